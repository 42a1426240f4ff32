"""Cost of the peak-corrected trapezoid rule against the solve time it saves (issue 15 item 3).

The peak rule (``[frequency] quadrature = "peak"``, :func:`impmob_uq.physics.spectral.peak_corrections`)
exists to let the coupled solver run on fewer frequencies; it pays for itself when its cost per
sample is well below the solve time of the points it saves. On the paper's MetOp-size case
(:func:`impmob_uq.paper_data.metop_like_system`, 1 rigid + 21 carrier modes, 8 units with 13 modes,
the natural frequencies of every sample scattered by +-10 % / +-15 %), measured in the same run:

* the solve per sample (:func:`impmob_uq.solver.solve`, batched, the fused kernel when numba is
  installed) on log grids of 1200 points (the trapezoid rule's fixed grid) and of the peak rule's
  337-500 points, with 16 channels (interface acceleration and force per unit) and 37 (plus the
  free interface accelerations and the modal-mass accelerations);
* the reduction per sample as the runner does it (:func:`impmob_uq.runner.reduction.reduce_psd`'s
  arithmetic): the trapezoid rule, the peak rule's numpy twin and its compiled twin
  (:mod:`impmob_uq.physics.peak_fused`), with and without the one-third-octave band mean squares;
* the break-even: solve time saved going from 1200 points to n, over the peak rule's extra cost on
  n points (the ratio must be well above 1).

It also checks that the two twins agree (1e-12 of the mean square). Run with one BLAS thread:
``python benchmarks/bench_quadrature.py [--samples 128]``.
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import time

import numpy as np

from impmob_uq.paper_data import metop_like_system
from impmob_uq.physics.spectral import (
    HAVE_PEAK_FUSED,
    band_weights,
    octave_bands,
    peak_corrections,
    trapezoid_weights,
)
from impmob_uq.solver import solve
from bench_solver import batched_system  # the same scattered samples as the solver benchmarks

TRAPEZOID_POINTS = 1200
PEAK_POINTS = (337, 400, 500)
CHANNELS = {16: {"include_free": False, "include_modal": False}, 37: {"include_free": True, "include_modal": True}}


def best_time(fn, repeat=3):
    """Min over ``repeat`` runs of the thread's CPU time [s] and the last result."""
    best, out = np.inf, None
    for _ in range(repeat):
        c = time.thread_time()
        out = fn()
        best = min(best, time.thread_time() - c)
    return best, out


def reductions(f, psd, edges):
    """The runner's reductions of ``psd`` (S, n_f, n_ch): callables by name."""
    w = trapezoid_weights(f)
    wb = None if edges is None else band_weights(f, edges).T  # (n_f, n_bands)

    spans = [] if wb is None else [(np.flatnonzero(wb[:, b])[[0, -1]] + [0, 1]) if wb[:, b].any() else (0, 0)
                                   for b in range(wb.shape[1])]

    def trapezoid():  # as reduce_psd: the bands over the points they touch
        ms = np.sum(psd * w[:, None], axis=-2)
        if wb is None:
            return ms, None
        band = np.zeros((psd.shape[0], wb.shape[1], psd.shape[-1]))
        for b, (i0, i1) in enumerate(spans):
            band[:, b] = np.sum(psd[:, i0:i1] * wb[i0:i1, b][:, None], axis=-2)
        return ms, band

    def peak(compiled):
        def run():
            ms, band = trapezoid()
            total, extra = peak_corrections(f, psd, edges, axis=-2, use_compiled=compiled)
            return ms + total, None if band is None else band + extra
        return run

    out = {"trapezoid": trapezoid, "peak numpy": peak(False)}
    if HAVE_PEAK_FUSED:
        out["peak compiled"] = peak(True)
    return out


def main(n_samples=128):
    system = batched_system(metop_like_system(), n_samples)
    bands = octave_bands(20.0, 2000.0, 3)
    grids = {n: np.geomspace(20.0, 2000.0, n) for n in (TRAPEZOID_POINTS,) + PEAK_POINTS}
    solve(batched_system(metop_like_system(), 2), grids[PEAK_POINTS[0]], check_truncation=False)  # JIT warm-up
    peak_corrections(grids[PEAK_POINTS[0]], np.ones((2, PEAK_POINTS[0])), bands)  # JIT warm-up
    print(f"MetOp-size case, {n_samples} samples; times per sample [us] (thread CPU time, min of 3); "
          f"compiled peak twin: {HAVE_PEAK_FUSED}")
    for n_ch, kw in CHANNELS.items():
        solve_us, psds = {}, {}
        for n, f in grids.items():
            t, r = best_time(lambda f=f, kw=kw: solve(system, f, check_truncation=False, **kw))
            solve_us[n] = 1e6 * t / n_samples
            psds[n] = np.ascontiguousarray(r.psd)
            assert psds[n].shape[-1] == n_ch, psds[n].shape
        print(f"\n{n_ch} channels: solve {TRAPEZOID_POINTS} points {solve_us[TRAPEZOID_POINTS]:.0f} us")
        print(f"{'points':>6} {'bands':>5} {'solve':>7} {'trapezoid':>9} {'peak np':>8} {'peak jit':>8} "
              f"{'np/trap':>7} {'jit/trap':>8} {'np/jit':>6} {'saved':>7} {'saved/jit extra':>15} {'twins':>8}")
        for n in PEAK_POINTS:
            f = grids[n]
            for edges in (None, bands):
                red = reductions(f, psds[n], edges)
                us = {}
                outs = {}
                for name, fn in red.items():
                    t, outs[name] = best_time(fn)
                    us[name] = 1e6 * t / n_samples
                saved = solve_us[TRAPEZOID_POINTS] - solve_us[n]
                jit = us.get("peak compiled", np.nan)
                extra = jit - us["trapezoid"]
                agree = np.nan
                if "peak compiled" in outs:
                    a, b = outs["peak numpy"], outs["peak compiled"]
                    agree = np.max(np.abs(a[0] - b[0]) / a[0])
                    if edges is not None:
                        agree = max(agree, np.max(np.abs(a[1] - b[1]) / a[0][:, None, :]))
                print(f"{n:>6} {'1/3' if edges is not None else '-':>5} {solve_us[n]:>7.0f} {us['trapezoid']:>9.1f} "
                      f"{us['peak numpy']:>8.1f} {jit:>8.1f} {us['peak numpy'] / us['trapezoid']:>7.1f} "
                      f"{jit / us['trapezoid']:>8.2f} {us['peak numpy'] / jit:>6.1f} {saved:>7.0f} "
                      f"{saved / max(extra, 1e-3):>15.1f} {agree:>8.1e}")
    print("\nsaved: solve time of 1200 points minus that of n; saved/jit extra: over the compiled peak "
          "rule's cost above the trapezoid rule's on n points (break-even at 1); twins: largest "
          "|numpy - compiled| / mean square")


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--samples", type=int, default=128)
    main(ap.parse_args().samples)
