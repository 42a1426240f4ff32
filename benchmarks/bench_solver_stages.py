"""Where the time of one sample goes: the stage split of the fused kernel (issue 15 item 1).

The MetOp-size case of bench_solver.py (the rigid base motion R and 21 carrier modes, 8 units /
13 modes, 1200 frequencies, 16 outputs: interface acceleration and force of each unit, PSD and
rms), 64 samples per call, one BLAS thread. The symmetric kernel (frequency blocks of
``fused.FREQ_BLOCK``, each quantity a row [Re | Im] of the block, vectorized over it; the
receptances carry omega^2 and G_res is one more column of the block's BLAS product (22 columns:
R is no column of it but a constant added to the A0 rows), which then holds -A_c and A0 - R, so
that there is no separate accelerance stage; the elimination works in place on the product's
rows; every stage from the receptances on runs block by block) is run to the end of
each stage (``fused_transfer_functions(..., stop_after=k)``; stage 0 is the Python argument
packing and the compiled call alone), min of repeats, interleaved so that the load of a shared
machine hits every stage alike; the difference between consecutive stops is the stage's cost.
Times are the CPU time of the calling thread (``time.thread_time``; the kernel and the one BLAS
thread run on it), which a shared machine's other jobs disturb less than the wall clock; the
wall-clock figure of solve() + rms is printed beside it, and the load average.

The headline is solve() + rms as the runner does it (``runner.executor._solve_rows``):
``solve(..., psd_scale=, mean_square_weights=)`` with the trapezoid weights, so that the kernel
scales the PSDs and adds the mean squares while it stores them (the stage table's last stage
includes that), then the square root. Printed beside it, in the same run: the two passes over
the PSDs the runner made before (``psd * scale`` and ``np.sum(psd * w[:, None], axis=-2)``, the
same bits), the BLAS product ``psd @ w`` that earlier versions of this script timed as "the rms"
(not the runner's bits: 2e-15 apart), and the pure-numpy path.
Run:  python benchmarks/bench_solver_stages.py
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import time

import numpy as np
from bench_solver import batched_system

import impmob_uq.solver as sv
from impmob_uq.paper_data import metop_like_system
from impmob_uq.physics.spectral import trapezoid_weights

STAGES = ((0, "setup: argument packing, compiled call"), (1, "carrier receptances x omega^2 (Eq. 13)"),
          (2, "modal sums and G_res: A_c, A0 - R, BLAS per block"),
          (3, "free acceleration A0 = R + ... (Eqs. 21-22)"), (4, "unit apparent masses (Eq. 16)"),
          (5, "symmetric elimination (Eq. 25)"), (6, "back substitution"), (99, "PSD outputs (Eqs. 29-30)"))


def main(n_samples=64, repeat=12):
    if not sv.HAVE_FUSED:
        print("numba not installed: no compiled kernel to split")
        return None
    from impmob_uq.physics.fused import FREQ_BLOCK, PsdRequest

    system = metop_like_system()
    f = np.geomspace(20.0, 2000.0, 1200)
    sb = batched_system(system, n_samples)
    kw = {"include_free": False, "include_modal": False, "check_truncation": False}
    sv.solve(batched_system(system, 2), f, **kw)  # JIT warm-up
    omega = 2 * np.pi * f
    car, exc = sb.carrier, sb.excitation
    idx = [sb.unit_dof_indices(u.name) for u in sb.units]
    channels = sv.build_channels(sb, False, False)
    w = trapezoid_weights(f)
    scale = np.ones(n_samples)  # the runner's PSD scale (excitation-level parameters; 1 without them)
    request = PsdRequest(exc.input_psd(f), *sv._psd_columns(sb, idx, channels, False, False), sample_scale=scale,
                         weights=w)
    g = car.residual_compliance()
    runner_kw = kw | {"psd_scale": scale, "mean_square_weights": w}
    best = {k: np.inf for k, _ in STAGES} | {"solve": np.inf, "rms": np.inf, "numpy": np.inf, "plain": np.inf,
                                             "scale": np.inf, "sum": np.inf, "blas": np.inf}
    wall = {"solve": np.inf, "rms": np.inf}

    def timed(key, fn, *args, **kwargs):
        t, c = time.perf_counter(), time.thread_time()
        out = fn(*args, **kwargs)
        best[key] = min(best[key], time.thread_time() - c)
        if key in wall:
            wall[key] = min(wall[key], time.perf_counter() - t)
        return out

    for r in range(repeat):
        for k, _ in STAGES:
            timed(k, sv._compiled_transfer, omega, car, exc, g, None, sb.units, idx, request, stop_after=k)
        res = timed("solve", sv.solve, sb, f, **runner_kw)
        timed("rms", np.sqrt, res.mean_square)
        psd = timed("plain", sv.solve, sb, f, **kw).psd
        scaled = timed("scale", lambda x: x * scale[:, None, None], psd)
        ms_ref = timed("sum", lambda x: np.sum(x * w[:, None], axis=-2), scaled)
        timed("blas", lambda x: np.sqrt(x.transpose(0, 2, 1) @ w), psd)
        if r < 2:
            psd_np = timed("numpy", sv.solve, sb, f, use_compiled=False, **kw).psd
    assert np.array_equal(res.mean_square, ms_ref) and np.array_equal(res.psd, scaled)
    ms = {k: v / n_samples * 1e3 for k, v in best.items()}
    ms_wall = {k: v / n_samples * 1e3 for k, v in wall.items()}
    err = float(np.max(np.abs(psd_np - psd) / np.max(np.abs(psd), axis=1, keepdims=True)))
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"MetOp-size case, {n_samples} samples per call, CPU ms per sample of this thread (min of {repeat}); "
          f"frequency block {FREQ_BLOCK}; load average {load:.1f} on {os.cpu_count()} cores")
    prev = 0.0
    for k, name in STAGES:
        print(f"  {name:<55s} {ms[k] - prev:7.3f}  (cumulative {ms[k]:.3f})")
        prev = ms[k]
    print(f"  {'sqrt of the mean squares the kernel added':<55s} {ms['rms']:7.3f}")
    print(f"solve() + rms, the runner's (scale and sums in the kernel) {ms['solve'] + ms['rms']:7.3f}  "
          f"(wall clock {ms_wall['solve'] + ms_wall['rms']:.3f})")
    print("the same bits as the runner's former passes over the PSDs:")
    print(f"  {'plain solve()':<55s} {ms['plain']:7.3f}")
    print(f"  {'psd * scale[:, None, None]':<55s} {ms['scale']:7.3f}")
    print(f"  {'np.sum(psd * w[:, None], axis=-2)':<55s} {ms['sum']:7.3f}")
    print(f"  {'solve() + those two passes':<55s} {ms['plain'] + ms['scale'] + ms['sum']:7.3f}")
    print(f"  {'(psd @ w, BLAS: the former rms line, other bits)':<55s} {ms['blas']:7.3f}")
    print(f"pure-numpy path (same numbers, max rel diff {err:.1e})    {ms['numpy']:7.3f}  "
          f"ratio {ms['numpy'] / ms['solve']:.1f}x")
    return ms | {"solve_wall": ms_wall["solve"], "rms_wall": ms_wall["rms"]}


if __name__ == "__main__":
    main()
