"""Adaptive analysis grid against the fixed log grid on the shipped uq studies (issue 15 item 3).

For each study (nominal system): the points of the adaptive grid
(:func:`impmob_uq.solver.adaptive_frequency_grid`, rms tolerance 1e-3, third-octave band mean
squares 1e-2) and of the fixed grid, the largest relative rms error of a channel on each and
the largest third-octave band error, against a 30000-point log grid (the oracle: 0.015 % steps),
and the fewest log points that meet the rms tolerance alone. The acoustic study is left out by
default (its reference solve takes minutes): pass its name to include it.
Run:  python benchmarks/bench_adaptive_grid.py [study ...]
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import sys  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from impmob_uq.physics.grid import adaptive_grid  # noqa: E402
from impmob_uq.physics.spectral import band_mean_square, octave_bands, rms  # noqa: E402
from impmob_uq.solver import adaptive_frequency_grid, solve  # noqa: E402
from impmob_uq.study.config import load_study  # noqa: E402

STUDIES = Path(__file__).resolve().parents[1] / "studies"
DEFAULT = ("quick", "metop_panel_uq", "metop_panel_uq_plate", "metop_panel_equipment")


def errors(system, f, ref_rms, ref_bands, bands):
    psd = solve(system, f, check_truncation=False).psd
    e = float(np.max(np.abs(rms(f, psd, axis=-2) / ref_rms - 1)))
    b = band_mean_square(f, psd, bands, axis=-2)
    be = float(np.max(np.abs(b - ref_bands) / np.maximum(ref_bands, 1e-2 * ref_rms[None] ** 2)))
    return e, be


def main(names=DEFAULT):
    print(f"{'study':<24} {'adaptive':>8} {'rms err':>8} {'band err':>8} | {'fixed':>6} {'rms err':>8} "
          f"{'band err':>8} | {'log n for rms 1e-3':>18}")
    rows = []
    for name in names:
        st = load_study(STUDIES / f"{name}.toml")
        s, fr = st.system, st.frequency
        fine = np.geomspace(fr.min_hz, fr.max_hz, 30000)
        bands = octave_bands(fr.min_hz, fr.max_hz, 3)
        pf = solve(s, fine, check_truncation=False).psd
        ref_rms, ref_b = rms(fine, pf, axis=-2), band_mean_square(fine, pf, bands, axis=-2)
        g = adaptive_frequency_grid(s, fr.min_hz, fr.max_hz)
        ea, ba = errors(s, g.f_hz, ref_rms, ref_b, bands)
        ex, bx = errors(s, st.f_hz, ref_rms, ref_b, bands)
        n_rms = adaptive_grid(lambda f, s=s: solve(s, f, check_truncation=False).psd, fr.min_hz, fr.max_hz).f_hz.size
        print(f"{name:<24} {g.f_hz.size:8d} {ea:8.1e} {ba:8.1e} | {st.f_hz.size:6d} {ex:8.1e} {bx:8.1e} | {n_rms:18d}")
        rows.append(dict(study=name, adaptive=g.f_hz.size, rms_err=ea, band_err=ba, fixed=st.f_hz.size,
                         fixed_rms_err=ex, fixed_band_err=bx, log_points_rms=n_rms))
    return rows


if __name__ == "__main__":
    main(tuple(sys.argv[1:]) or DEFAULT)
