"""Adaptive analysis grid (issue 15 item 3): physics/grid.py adaptive_grid,
solver.adaptive_frequency_grid (nominal and pilot samples) and the study keys of
[frequency] spacing = "adaptive".

Oracles: scipy's adaptive quadrature (quad) of a closed-form resonance, and the trapezoid rms
and band mean squares on a 30000-point log grid (0.015 % steps, 30 x finer than the sharpest
half-power band of the studies, Q = 50: its own error is below 1e-8).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from impmob_uq.errors import InputError
from impmob_uq.physics.grid import adaptive_grid
from impmob_uq.physics.spectral import band_mean_square, octave_bands, rms
from impmob_uq.solver import adaptive_frequency_grid, solve
from impmob_uq.study.config import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"
FINE = 30000


def sdof(f, f0=150.0, zeta=0.02):
    """|H|^2 of a base-driven oscillator (transmissibility squared), closed form."""
    r = f / f0
    return (1 + (2 * zeta * r) ** 2) / ((1 - r**2) ** 2 + (2 * zeta * r) ** 2)


def two_peaks(f):
    return np.stack([sdof(f), sdof(f, 700.0, 0.01)], axis=-1)


def exact_rms(f0, zeta):
    return np.sqrt(quad(sdof, 20.0, 2000.0, args=(f0, zeta), points=[f0], limit=500, epsabs=0, epsrel=1e-12)[0])


@pytest.mark.parametrize("placement", ["auto", "peaks", "log"])
def test_single_resonances_against_quad(placement):
    # the estimate is the error against the 12000-point reference grid, whose own error is the
    # h^2/6 bias of the trapezoid rule in f on a log grid (h = 3.8e-4: 2.4e-8 on the mean square,
    # 1.2e-8 on the rms): so it must equal the error against quad to 5e-8, and be below 1e-4
    g = adaptive_grid(two_peaks, 20.0, 2000.0, tolerance=1e-4, placement=placement)
    assert g.converged and g.rms_error <= 1e-4 and g.n_rows == 1
    errs = [abs(rms(g.f_hz, two_peaks(g.f_hz)[:, k]) / exact_rms(f0, z) - 1)
            for k, (f0, z) in enumerate([(150.0, 0.02), (700.0, 0.01)])]
    assert max(errs) == pytest.approx(g.rms_error, abs=5e-8)
    assert g.f_hz[0] == 20.0 and g.f_hz[-1] == 2000.0 and np.all(np.diff(g.f_hz) > 0)


def test_peaks_placement_needs_fewer_points_than_a_log_grid():
    # two isolated peaks take 2 x 8 half-widths of 1-2 % out of two decades: the density of
    # "peaks" is high only there. Measured: 257 points against 645 for the log family.
    peaks = adaptive_grid(two_peaks, 20.0, 2000.0, tolerance=1e-4, placement="peaks")
    log = adaptive_grid(two_peaks, 20.0, 2000.0, tolerance=1e-4, placement="log")
    assert peaks.f_hz.size < 0.5 * log.f_hz.size
    # "auto" searches both and keeps the smaller
    auto = adaptive_grid(two_peaks, 20.0, 2000.0, tolerance=1e-4)
    assert auto.placement == "peaks" and np.array_equal(auto.f_hz, peaks.f_hz)


def test_band_edges_are_grid_points_and_the_band_error_is_measured():
    edges = [[100.0, 200.0], [500.0, 1000.0]]
    g = adaptive_grid(two_peaks, 20.0, 2000.0, band_edges_hz=edges)
    assert {20.0, 100.0, 200.0, 500.0, 1000.0, 2000.0} <= set(g.f_hz.tolist())
    fine = np.geomspace(20.0, 2000.0, FINE)
    ref, got = band_mean_square(fine, two_peaks(fine), edges, axis=0), band_mean_square(g.f_hz, two_peaks(g.f_hz),
                                                                                          edges, axis=0)
    total = np.trapezoid(two_peaks(fine), fine, axis=0)
    true = np.max(np.abs(got - ref) / np.maximum(ref, 1e-2 * total))
    # equal up to the fine grid's own band error (its edges fall between points: 1.5e-8 here)
    assert g.band_error == pytest.approx(true, abs=1e-6)
    # a band tolerance, when asked, binds too
    tight = adaptive_grid(two_peaks, 20.0, 2000.0, band_edges_hz=edges, band_tolerance=1e-4)
    assert tight.band_error <= 1e-4 and tight.f_hz.size >= g.f_hz.size


def test_bad_input():
    one = lambda f: sdof(f)[:, None]
    with pytest.raises(InputError, match="tolerance"):
        adaptive_grid(one, 20.0, 2000.0, tolerance=2.0)
    with pytest.raises(InputError, match="range"):
        adaptive_grid(one, 200.0, 20.0)
    with pytest.raises(InputError, match="placement"):
        adaptive_grid(one, 20.0, 2000.0, placement="graded")
    with pytest.raises(InputError, match="band_tolerance"):
        adaptive_grid(one, 20.0, 2000.0, band_tolerance=0.0)


def _solve(system, f):
    """Solve in slices (a batched system on the fine grid is large)."""
    n = int(np.prod(system.carrier.natural_frequency_hz.shape[:-1]))
    step = max(64, 4096 // max(n, 1))
    return np.concatenate([solve(system, f[i:i + step], check_truncation=False).psd for i in range(0, f.size, step)],
                          axis=-2)


def _check_estimates(system, fr, samples, check):
    """Every pilot row's estimate (rms, bands) and every check row's rms error against the fine grid."""
    g = adaptive_frequency_grid(system, fr.min_hz, fr.max_hz, samples=samples, check_samples=check)
    assert g.converged and g.rms_error <= 1e-3
    fine = np.geomspace(fr.min_hz, fr.max_hz, FINE)
    bands = octave_bands(fr.min_hz, fr.max_hz, 3)
    pf, pg = _solve(system, fine)[None], _solve(system, g.f_hz)[None]
    if samples is not None:
        pf, pg = np.concatenate([pf, _solve(samples, fine)]), np.concatenate([pg, _solve(samples, g.f_hz)])
    e = np.max(np.abs(rms(g.f_hz, pg, axis=-2) / rms(fine, pf, axis=-2) - 1), axis=-1)
    assert e.size == g.n_rows
    np.testing.assert_allclose(e, g.row_rms_errors, rtol=0, atol=2e-6)  # the estimate is the error
    ref_b, got_b = band_mean_square(fine, pf, bands, axis=-2), band_mean_square(g.f_hz, pg, bands, axis=-2)
    ms = np.trapezoid(pf, fine, axis=-2)[:, None]
    be = np.max(np.abs(got_b - ref_b) / np.maximum(ref_b, 1e-2 * ms), axis=(1, 2))
    np.testing.assert_allclose(be, g.row_band_errors, rtol=0, atol=1e-4)
    # the held-out rows: their reported errors are their errors against the fine grid
    ec = np.max(np.abs(rms(g.f_hz, _solve(check, g.f_hz), axis=-2) / rms(fine, _solve(check, fine), axis=-2) - 1),
                axis=-1)
    np.testing.assert_allclose(ec, g.check_rms_errors, rtol=0, atol=2e-6)
    return g


# points measured by benchmarks/bench_adaptive_grid.py (placement "auto" chose "peaks" on all
# three): quick 206 (its fixed 200-point grid is off by 4.6e-2 in rms), metop_panel_uq 485 (fixed
# 500: 9.9e-4 on held-out samples), metop_panel_equipment 1423 (fixed 500: 1.1e-2); the bounds
# leave room for rounding in the bisection
@pytest.mark.parametrize("name, most", [("quick", 260), pytest.param("metop_panel_uq", 500, marks=pytest.mark.slow),
                                        pytest.param("metop_panel_equipment", 1500, marks=pytest.mark.slow)])
def test_shipped_studies_estimates_are_the_errors_against_a_fine_grid(name, most):
    study = load_study(STUDIES / f"{name}.toml")
    args = study.system, study.space, study.parameter_targets
    g = _check_estimates(study.system, study.frequency, study.frequency.pilot(*args), study.frequency.check(*args))
    assert g.n_rows == 17 and g.check_rms_errors.size == 16  # the nominal and 16 pilot samples; 16 held out
    assert g.f_hz.size <= most


def _quick_text(frequency_lines):
    text = (STUDIES / "quick.toml").read_text()
    start = text.index("[frequency]")
    end = text.index("\n[", start + 1)
    return text[:start] + "[frequency]\n" + frequency_lines + text[end:]


def test_study_keys_of_an_adaptive_grid():
    fixed = load_study(STUDIES / "quick.toml")
    fr = fixed.frequency
    lines = f"min_hz = {fr.min_hz}\nmax_hz = {fr.max_hz}\npoints = 1000\n"
    study = load_study(_quick_text(lines + 'spacing = "adaptive"\ntolerance = 1e-3\npilot_samples = 4\n'
                                           'check_samples = 3\n'), base_dir=STUDIES)
    g = study.frequency.result
    assert study.frequency.spacing == "adaptive" and np.array_equal(study.f_hz, g.f_hz)
    assert g.n_rows == 5 and g.converged and study.f_hz.size < 1000 and g.check_rms_errors.size == 3
    # the same grid from the settings' own method, and the note that records it
    again = study.frequency.adaptive(fixed.system, fixed.space, fixed.parameter_targets)
    assert np.array_equal(again.f_hz, g.f_hz)
    note = [n for n in study.notes if n.startswith("frequency: adaptive grid")]
    assert len(note) == 1 and f"{g.f_hz.size} points" in note[0] and f"{g.rms_error:.1e}" in note[0]
    assert f"3 held-out samples: largest rms error {g.check_rms_error:.1e}" in note[0]
    # no pilot: the nominal alone
    nominal = load_study(_quick_text(lines + 'spacing = "adaptive"\npilot_samples = 0\ncheck_samples = 0\n'
                                             'placement = "log"\n'), base_dir=STUDIES)
    assert nominal.frequency.result.n_rows == 1 and nominal.frequency.result.placement == "log"
    assert nominal.frequency.result.check_rms_errors.size == 0
    for key in ("tolerance = 1e-3", "pilot_samples = 4", "check_samples = 4", 'placement = "log"',
                "band_tolerance = 0.1"):
        with pytest.raises(Exception, match=key.split(" ")[0]):
            load_study(_quick_text(lines + f'spacing = "log"\n{key}\n'), base_dir=STUDIES)
    with pytest.raises(Exception, match="placement"):
        load_study(_quick_text(lines + 'spacing = "adaptive"\nplacement = "graded"\n'), base_dir=STUDIES)
    # the default stays the fixed grid, with no note
    assert np.array_equal(fixed.f_hz, np.geomspace(fr.min_hz, fr.max_hz, fr.points))
    assert not any(n.startswith("frequency:") for n in fixed.notes)


def test_a_grid_one_point_longer_than_the_solve_slices():
    # adaptive_frequency_grid solves a batch of k samples in slices of max(64, 4096 // k)
    # frequencies; with 16 samples (slices of 256) a 257-point grid used to leave a 1-point slice,
    # which solve refuses ("at least 2 frequencies"). The slices are now near-equal halves.
    study = load_study(STUDIES / "quick.toml")
    pilot = study.frequency.pilot(study.system, study.space, study.parameter_targets)
    assert pilot.carrier.natural_frequency_hz.shape[0] == 16
    g = adaptive_frequency_grid(study.system, 20.0, 2000.0, samples=pilot, band_fraction=None, reference_points=257,
                                placement="log")
    assert g.reference_points == 257 and g.n_rows == 17


@pytest.mark.parametrize("placement", ["peaks", "log"])
def test_peak_rule_sizes_the_grid_on_the_check_rows_with_a_margin(placement):
    # quadrature "peak": the held-out check rows size the grid with the pilots, each row's rms
    # within PEAK_SIZING_MARGIN x tolerance (5e-4), and n is taken only when n + max(2, 3 % n)
    # passes too. The pilot (150 Hz, zeta 0.02) alone is integrated on 20 points, where the
    # check row's sharper mode (700 Hz, zeta 0.005) is off by 2.9e-2 ("peaks") and 9.4e-3 ("log")
    # against quad: before the check rows sized the grid, that was the grid. Oracle: quad of the
    # closed forms; measured: the check row 4.5e-4 on 28 points ("peaks"), 3.7e-4 on 31 ("log"), 5e-4 asked
    from impmob_uq.physics.grid import PEAK_SAFETY_FRACTION, PEAK_SIZING_MARGIN

    def pilot(f):
        return sdof(f)[:, None]

    def check(f):
        return sdof(f, 700.0, 0.005)[None, :, None]

    g = adaptive_grid(pilot, 20.0, 2000.0, tolerance=1e-3, quadrature="peak", placement=placement, check_of=check)
    bound = PEAK_SIZING_MARGIN * 1e-3
    assert g.converged and g.check_rms_errors.size == 1 and g.check_rms_errors[0] <= bound
    assert g.rms_error <= bound and g.n_rows == 1
    for f0, z in ((150.0, 0.02), (700.0, 0.005)):
        got = rms(g.f_hz, sdof(g.f_hz, f0, z), quadrature="peak")
        assert abs(got / exact_rms(f0, z) - 1) <= bound + 1e-7  # the reference grid's own error: 1e-8
    if placement == "log":  # the safety step: the next log grid holds as well
        n = g.f_hz.size
        f = np.geomspace(20.0, 2000.0, n + max(2, int(PEAK_SAFETY_FRACTION * n)))
        for f0, z in ((150.0, 0.02), (700.0, 0.005)):
            assert abs(rms(f, sdof(f, f0, z), quadrature="peak") / exact_rms(f0, z) - 1) <= bound + 1e-7
    # the trapezoid rule keeps its sizing: the check row is reported, not bound
    t = adaptive_grid(pilot, 20.0, 2000.0, tolerance=1e-3, placement=placement, check_of=check)
    assert t.rms_error <= 1e-3 and t.check_rms_errors[0] > 1e-3
