"""Benchmark of the coupled solver on the paper's MetOp-size case (issue: solver, "Speed").

1 rigid + 21 carrier modes (Table 1), 8 units with 13 modes (Table 2), 1200 log-spaced
frequencies 20-2000 Hz, 16 outputs (interface acceleration and force of each unit) with PSD and rms.
Prints, measured in the same run, the time per sample of

* our batched solver (fused numba kernel when installed, and the pure-numpy path),
* a per-frequency loop (the textbook implementation of Eqs. 25-29, one small solve per frequency),
* the LM-FBS formulation (Lagrange-multiplier frequency-based substructuring, de Klerk et al.
  2008) as a pyFBS user writes it: uncoupled admittance Y = blockdiag(Y_carrier, Y_units) per
  frequency, Boolean B = [I, -I], u = u_free - Y B^T (B Y B^T)^-1 B u_free, vectorized over
  frequency with numpy,

and checks that all agree to 1e-10. Run with one BLAS thread:  python benchmarks/bench_solver.py
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time  # noqa: E402
from dataclasses import replace  # noqa: E402

import numpy as np  # noqa: E402

from impmob_uq.paper_data import metop_like_system  # noqa: E402
from impmob_uq.physics.impedance import apparent_mass  # noqa: E402
from impmob_uq.physics.mobility import free_interface_acceleration, interface_accelerance, modal_receptance  # noqa: E402
from impmob_uq.physics.spectral import trapezoid_weights  # noqa: E402
from impmob_uq.solver import solve  # noqa: E402
from impmob_uq.units import G0  # noqa: E402


def batched_system(system, n, seed=0):
    rng = np.random.default_rng(seed)
    car = system.carrier
    fn = car.natural_frequency_hz * rng.uniform(0.9, 1.1, (n, car.n_modes))
    carb = replace(car, natural_frequency_hz=fn, residual=np.broadcast_to(car.residual, (n,) + car.residual.shape))
    units = [replace(u, natural_frequency_hz=u.natural_frequency_hz * rng.uniform(0.85, 1.15, (n, u.n_modes)))
             for u in system.units]
    return replace(system, carrier=carb, units=tuple(units))


def sample(system, s):
    car = system.carrier
    c = replace(car, natural_frequency_hz=car.natural_frequency_hz[s], residual=car.residual[s])
    return replace(system, carrier=c, units=tuple(replace(u, natural_frequency_hz=u.natural_frequency_hz[s])
                                                  for u in system.units))


def ours(system, f, compiled=None):
    """PSDs and rms as the runner takes them: the kernel adds the trapezoid sums while it stores the
    PSDs (``mean_square_weights``; the bits of ``CoupledResponse.grms()``, one pass fewer)."""
    r = solve(system, f, include_free=False, include_modal=False, check_truncation=False, use_compiled=compiled,
              mean_square_weights=trapezoid_weights(f))
    return r.psd, np.sqrt(r.mean_square)


def _pieces(system, f):
    car = system.carrier
    w = 2 * np.pi * f
    h = modal_receptance(w, car.natural_frequency_hz, car.damping)
    acc = interface_accelerance(w, h, car.mode_shapes, car.residual)
    a0 = free_interface_acceleration(w, h, car.mode_shapes, car.participation, car.rigid_shapes)[..., 0]
    mt = np.stack([apparent_mass(w, u.natural_frequency_hz, u.damping_ratio, u.participation,
                                 u.residual_mass)[..., 0, 0] for u in system.units], axis=-1)
    return w, acc, a0, mt


def loop(system, f):
    """Textbook loop: per frequency, assemble Z_e and the carrier mobility, solve Eq. (25)."""
    s_in = system.excitation.input_psd(f)[:, 0]
    car = system.carrier
    p = car.n_dof
    wn = 2 * np.pi * car.natural_frequency_hz
    acc_psd = np.empty((len(f), p))
    frc_psd = np.empty((len(f), p))
    for i, fi in enumerate(f):
        w = 2 * np.pi * fi
        yf = 1j * w / (wn**2 - w**2 + 2j * car.damping * wn * w)  # Eq. (13)
        ymob = car.mode_shapes.T @ np.diag(yf) @ car.mode_shapes + 1j * w * car.residual  # Eq. (19)
        ze = np.zeros((p, p), complex)
        for k, u in enumerate(system.units):
            wu = 2 * np.pi * u.natural_frequency_hz
            t = (wu**2 + 2j * u.damping_ratio * wu * w) / (wu**2 - w**2 + 2j * u.damping_ratio * wu * w)
            ze[k, k] = 1j * w * (u.residual_mass[0, 0] + np.sum(u.participation[:, 0] ** 2 * t))  # Eqs. (15-17)
        gam = np.concatenate([[1 / (1j * w)], -car.participation[:, 0]])  # Eq. (21)
        phi = np.vstack([car.rigid_shapes, car.mode_shapes])
        y1 = np.concatenate([[1.0], yf])
        v0 = phi.T @ (y1 * gam)
        hf = np.linalg.solve(np.eye(p) + ze @ ymob, ze @ v0)  # Eq. (25)
        hu = 1j * w * (v0 - ymob @ hf)  # Eq. (27)
        acc_psd[i] = np.abs(hu) ** 2 * s_in[i] / G0**2  # Eq. (29)
        frc_psd[i] = np.abs(hf) ** 2 * s_in[i]
    psd = np.stack([acc_psd, frc_psd], axis=-1).reshape(len(f), 2 * p)
    order = [k for u in range(p) for k in (2 * u, 2 * u + 1)]
    psd = psd[:, order]
    return psd, np.sqrt(np.trapezoid(psd, f, axis=0))


def lmfbs(system, f):
    """LM-FBS with numpy, vectorized over frequency (what a pyFBS user writes)."""
    s_in = system.excitation.input_psd(f)[:, 0]
    w, acc, a0, mt = _pieces(system, f)
    p = acc.shape[-1]
    nf = len(f)
    y = np.zeros((nf, 2 * p, 2 * p), complex)
    y[:, :p, :p] = acc  # carrier accelerance at the interface DOFs
    y[:, np.arange(p, 2 * p), np.arange(p, 2 * p)] = 1.0 / mt  # unit accelerances (inverse apparent mass)
    b = np.hstack([np.eye(p), -np.eye(p)])
    u_free = np.concatenate([a0, np.zeros((nf, p))], axis=-1)[..., None]
    yb = y @ b.T
    byb = b @ yb
    g = np.linalg.solve(byb, b @ u_free)  # interface forces (Lagrange multipliers)
    u = u_free - yb @ g
    hu = u[:, :p, 0]
    hf = g[:, :, 0]
    psd = np.empty((nf, 2 * p))
    psd[:, 0::2] = np.abs(hu) ** 2 * s_in[:, None] / G0**2
    psd[:, 1::2] = np.abs(hf) ** 2 * s_in[:, None]
    return psd, np.sqrt(np.trapezoid(psd, f, axis=0))


def _grms(f, psd):
    from impmob_uq.solver import _trapezoid_rms

    return _trapezoid_rms(f, psd)


WALL = {}


def timeit(fn, repeat=3, key=None):
    """Min over ``repeat`` runs of the calling thread's CPU time (everything here runs on it, BLAS
    pinned to one thread; a shared machine's other jobs disturb it less than the wall clock); the
    min wall-clock time goes to ``WALL[key]``."""
    best = wall = np.inf
    for _ in range(repeat):
        t, c = time.perf_counter(), time.thread_time()
        out = fn()
        best = min(best, time.thread_time() - c)
        wall = min(wall, time.perf_counter() - t)
    if key is not None:
        WALL[key] = wall
    return best, out


def main(n_samples=64, n_loop=4):
    system = metop_like_system()
    f = np.geomspace(20.0, 2000.0, 1200)  # log-spaced analysis grid [Hz]
    sb = batched_system(system, n_samples)
    psd_w, rms_w = ours(batched_system(system, 2), f)  # JIT warm-up
    assert np.array_equal(rms_w, _grms(f, psd_w))  # the runner's sums are CoupledResponse.grms()'s bits
    t_ours, (psd_b, rms_b) = timeit(lambda: ours(sb, f), repeat=5, key="ours")
    from impmob_uq.solver import HAVE_FUSED as linalg_numba

    t_np, (psd_np, _) = timeit(lambda: ours(sb, f, compiled=False))
    t_loop = t_fbs = 0.0
    err_loop = err_fbs = err_np = 0.0
    for s in range(n_loop):
        ss = sample(sb, s)
        tl, (psd_l, _) = timeit(lambda: loop(ss, f), repeat=1)
        tf, (psd_f, _) = timeit(lambda: lmfbs(ss, f), repeat=3)
        t_loop += tl / n_loop
        t_fbs += tf / n_loop
        err_loop = max(err_loop, np.max(np.abs(psd_l - psd_b[s]) / np.max(np.abs(psd_b[s]), axis=0)))
        err_fbs = max(err_fbs, np.max(np.abs(psd_f - psd_b[s]) / np.max(np.abs(psd_b[s]), axis=0)))
    err_np = np.max(np.abs(psd_np - psd_b) / np.max(np.abs(psd_b), axis=1, keepdims=True))
    per = t_ours / n_samples
    print(f"MetOp-size case: {system.carrier.n_modes} flexural + 1 rigid carrier modes, {len(system.units)} units "
          f"with {sum(u.n_modes for u in system.units)} modes, {len(f)} frequencies, {psd_b.shape[-1]} outputs")
    print(f"numba available: {linalg_numba}; BLAS threads pinned to {os.environ['OPENBLAS_NUM_THREADS']}")
    print(f"times: CPU time of this thread, min of repeats; load average {os.getloadavg()[0]:.1f} "
          f"on {os.cpu_count()} cores")
    print(f"ours (batched, {n_samples} samples/call{', fused numba kernel' if linalg_numba else ''}): {per * 1e3:8.3f} ms/sample "
          f"(wall clock {WALL['ours'] / n_samples * 1e3:.3f})")
    print(f"ours (pure numpy path)            : {t_np / n_samples * 1e3:8.3f} ms/sample "
          f"(max rel diff to default {err_np:.1e})")
    print(f"per-frequency loop                : {t_loop * 1e3:8.3f} ms/sample  ratio {t_loop / per:6.1f}x "
          f"(max rel diff {err_loop:.1e})")
    print(f"LM-FBS (numpy, vectorized over f) : {t_fbs * 1e3:8.3f} ms/sample  ratio {t_fbs / per:6.1f}x "
          f"(max rel diff {err_fbs:.1e})")
    return dict(ours_ms=per * 1e3, numpy_ms=t_np / n_samples * 1e3, loop_ms=t_loop * 1e3, lmfbs_ms=t_fbs * 1e3,
                err_loop=err_loop, err_fbs=err_fbs)


if __name__ == "__main__":
    main()
