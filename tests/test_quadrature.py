"""The peak-corrected trapezoid rule (impmob_uq.physics.spectral, quadrature = "peak") against
closed forms and scipy's adaptive quadrature, through the runner and through run_study.

Oracles (none from this package's rule):

* Miles' exact mean square of a base-driven oscillator under a flat ASD over 0..inf,
  ``pi/2 fn ASD (Q + 1/Q)`` (Newland, Appendix 1; ``miles_grms_exact``);
* Newland's closed-form mean squares of the paper's 2-DOF system under white base noise
  (``physics.two_dof.mean_square_response``, itself checked against a Lyapunov solution);
* scipy ``quad`` (adaptive Gauss-Kronrod, the peaks given as break points) for band mean squares;
* the trapezoid rule on a 1200-point grid (the issue's fixed grid) for a study run end to end.
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from impmob_uq.errors import InputError
from impmob_uq.physics.spectral import (
    QUADRATURES,
    band_mean_square,
    mean_square,
    miles_grms_exact,
    peak_corrections,
    rms,
)
from impmob_uq.physics.two_dof import mean_square_response, transfer_functions

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def transmissibility2(f, fn, q):
    """|T|^2 of a base-driven oscillator (absolute acceleration), closed form."""
    r = f / fn
    z = 1.0 / (2.0 * q)
    return (1 + (2 * z * r) ** 2) / ((1 - r**2) ** 2 + (2 * z * r) ** 2)


def _sdof_grid(n):
    # 0 Hz, then n log points over 1 Hz - 10 kHz: 100 Hz modes sit four decades from the top, the
    # tail above 10 kHz is 4 zeta^2 fn / 100 fn of the total (5e-8 at Q = 50)
    return np.concatenate([[0.0], np.geomspace(1.0, 1e4, n)])


@pytest.mark.parametrize("n, tol", [(80, 5e-5), (120, 3e-5), (200, 1e-5)])
def test_miles_exact_mean_square_on_coarse_grids_at_any_offset(n, tol, twin):
    # Q = 50 (half-width 1 % of fn) on 80-200 log points over four decades: steps of 12.4, 8.0
    # and 4.7 %, the peak undersampled 5-12 times. Measured over 8 offsets of the mode between two
    # points: the trapezoid rule is off by 27-280 % (n = 80), 32-160 % (120), 12-69 % (200); the
    # peak rule by at most 2.2e-5, 1.3e-5 and 3.6e-6
    f = _sdof_grid(n)
    step = f[51] / f[50]
    asd = 0.04  # g^2/Hz
    trap, peak = [], []
    for u in np.linspace(0.0, 1.0, 8, endpoint=False):
        fn = 100.0 * step**u
        exact = float(miles_grms_exact(fn, 50.0, asd)) ** 2
        psd = asd * transmissibility2(f, fn, 50.0)
        trap.append(abs(mean_square(f, psd) / exact - 1))
        peak.append(abs(mean_square(f, psd, quadrature="peak") / exact - 1))
    assert max(peak) < tol
    assert min(trap) > 1000 * max(peak)  # the error reduction, at the trapezoid's luckiest offset


@pytest.mark.parametrize("case, n, tol, gain", [
    ((0.5, 2.0, 0.05), 100, 5e-4, 300),   # the paper's Fig. 3 case: trapezoid 1.6e-1, peak 4.1e-4
    ((0.5, 2.0, 0.05), 200, 5e-5, 250),   # trapezoid 1.0e-2, peak 3.3e-5
    ((0.2, 1.05, 0.01), 300, 1e-2, 25),   # close modes (13 % apart), Q = 50: trapezoid 1.9-2.2e-1, peak 1.1e-3-7.1e-3
])
def test_two_dof_mean_squares_against_newland(case, n, tol, gain):
    alpha, lam, xi = case
    w = np.concatenate([[0.0], np.geomspace(0.01, 100.0, n)])  # Omega; the tails beyond are < 1e-6
    exact = mean_square_response(alpha, lam, xi, xi)
    frf = transfer_functions(w, alpha, lam, xi, xi)
    for h, ms in ((frf.carrier, exact.carrier), (frf.load, exact.load)):
        p = np.abs(h) ** 2
        e_trap = abs(mean_square(w, p) / ms - 1)
        e_peak = abs(mean_square(w, p, quadrature="peak") / ms - 1)
        assert e_peak < tol and e_trap > gain * e_peak


def test_modes_closer_than_the_fit_fall_back_to_the_trapezoid_rule():
    # tuned 2-DOF (alpha 0.05, lambda 1, xi 0.02): the load's two coupled peaks are 22 % apart
    # and the grid has 3.1 % steps, so the five points around either peak span the other and no
    # single-mode fit holds: no correction, the trapezoid rule's number exactly (3.5e-2 off)
    w = np.concatenate([[0.0], np.geomspace(0.01, 100.0, 300)])
    p = np.abs(transfer_functions(w, 0.05, 1.0, 0.02, 0.02).load) ** 2
    # (with the grid's end terms, PEAK_END_TERMS, the PSD's slope at 0 and at 100 times the steps'
    # squares: 4.3e-13 of the mean square here; without them the trapezoid number exactly)
    assert mean_square(w, p, quadrature="peak") == pytest.approx(mean_square(w, p), rel=1e-12, abs=0)
    from impmob_uq.physics import spectral

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(spectral, "PEAK_END_TERMS", False)
        assert mean_square(w, p, quadrature="peak") == mean_square(w, p)
    assert abs(mean_square(w, p) / mean_square_response(0.05, 1.0, 0.02, 0.02).load - 1) == pytest.approx(
        3.5e-2, rel=0.05)


def test_resolved_and_smooth_spectra_get_no_correction(twin, monkeypatch):
    from impmob_uq.physics import spectral

    f = np.geomspace(20.0, 2000.0, 3000)  # 0.15 % steps: Q = 50 (1 % half-width) is resolved
    psd = np.stack([transmissibility2(f, 300.0, 50.0), np.full(f.size, 0.01), f**-2.0, np.zeros(f.size)])
    # no peak gets a model: the only corrections are the grid's end terms (PEAK_END_TERMS) ...
    total, bands = peak_corrections(f, psd, [[100.0, 400.0], [25.0, 26.0]])
    assert np.all(bands[:, 0] == 0.0) and np.all(bands[:, 1] == 0.0)  # bands away from the grid's ends
    monkeypatch.setattr(spectral, "PEAK_END_TERMS", False)
    total_off, bands_off = peak_corrections(f, psd, [[100.0, 400.0], [25.0, 26.0]])
    assert np.all(total_off == 0.0) and np.all(bands_off == 0.0)
    monkeypatch.setattr(spectral, "PEAK_END_TERMS", True)
    # the constant's slope is zero (rounding: 1e-19 of its 19.8 mean square), zero stays zero
    assert abs(total[1]) < 1e-15 * 19.8 and total[3] == 0.0


def test_grid_end_terms_against_closed_forms(twin):
    # Euler-Maclaurin: the trapezoid rule errs by h^2/12 (f'(b) - f'(a)) + O(h^4) on a uniform grid.
    # f^-2 over 20-2000 Hz on 3000 uniform points (exactly 1/20 - 1/2000): 1.83e-4 off, with the end
    # terms (slopes from each end's three points) 6.7e-7
    f = np.linspace(20.0, 2000.0, 3000)
    exact = 1.0 / 20.0 - 1.0 / 2000.0
    trap = np.trapezoid(f**-2.0, f)
    assert trap / exact - 1 == pytest.approx(1.83e-4, rel=0.01)
    assert abs(mean_square(f, f**-2.0, quadrature="peak") / exact - 1) < 1e-6
    # a resonance cut by the band's end (bus_bdf's case): a mode at 197 Hz, zeta 0.02 (half-width
    # 3.9 Hz), a 150-200 Hz band on 40 log points (1.47 Hz steps at the top), against quad: the
    # trapezoid rule is 3.4e-3 low (the cancellation over a whole peak is gone), the rule 6.9e-4
    g = np.geomspace(150.0, 200.0, 40)

    def mode(x):
        return 1.0 / ((197.0**2 - x**2) ** 2 + (2 * 0.02 * 197.0 * x) ** 2)

    exact = quad(mode, 150.0, 200.0, points=[197.0], epsabs=0, epsrel=1e-13, limit=200)[0]
    assert np.trapezoid(mode(g), g) / exact - 1 == pytest.approx(-3.38e-3, rel=0.01)
    assert abs(mean_square(g, mode(g), quadrature="peak") / exact - 1) < 7e-4


def test_band_mean_squares_against_quad(twin):
    # two modes (230 and 1100 Hz, Q = 40) on a 150-point log grid over 20-2000 Hz (3.1 % steps,
    # the peaks' half-widths 1.25 %), one-third octave bands whose edges fall inside intervals
    from impmob_uq.physics.spectral import octave_bands

    def psd(f):
        return transmissibility2(f, 230.0, 40.0) + 0.3 * transmissibility2(f, 1100.0, 40.0)

    f = np.geomspace(20.0, 2000.0, 150)
    bands = octave_bands(20.0, 2000.0, 3)
    edges = np.clip(bands.edges_hz, 20.0, 2000.0)
    exact = np.array([quad(psd, lo, hi, points=[x for x in (230.0, 1100.0) if lo < x < hi] or None, limit=400,
                           epsabs=0, epsrel=1e-11)[0] for lo, hi in edges])
    total = exact.sum()
    err = {q: np.abs(band_mean_square(f, psd(f), bands, quadrature=q) - exact) / total for q in QUADRATURES}
    # relative to the total, measured: trapezoid 1.2e-1 at worst, peak 2.4e-4
    assert err["peak"].max() < 1e-3 and err["trapezoid"].max() > 20 * err["peak"].max()
    # the bands tile the range: their corrections add up to the total's
    np.testing.assert_allclose(band_mean_square(f, psd(f), bands, quadrature="peak").sum(),
                               mean_square(f, psd(f), quadrature="peak"), rtol=1e-12)


def test_rows_are_independent_and_any_axis_works(twin):
    rng = np.random.default_rng(4)
    f = np.geomspace(20.0, 2000.0, 120)
    fn = rng.uniform(40.0, 1500.0, (6, 3))
    psd = transmissibility2(f[None, None, :], fn[..., None], rng.uniform(10.0, 60.0, (6, 3))[..., None])
    edges = [[30.0, 95.5], [95.5, 400.0], [400.0, 1999.0]]
    total, bands = peak_corrections(f, psd, edges)
    assert total.shape == (6, 3) and bands.shape == (6, 3, 3)
    for i in range(6):
        for c in range(3):  # one row alone gives bit-identical numbers
            t1, b1 = peak_corrections(f, psd[i, c], edges)
            assert t1 == total[i, c] and np.array_equal(b1, bands[i, c])
    # frequency on the middle axis
    moved = np.moveaxis(psd, -1, 1)  # (6, F, 3)
    t2, b2 = peak_corrections(f, moved, edges, axis=1)
    np.testing.assert_array_equal(t2, total)
    np.testing.assert_array_equal(b2, np.moveaxis(bands, -1, 1))
    np.testing.assert_array_equal(mean_square(f, moved, axis=1, quadrature="peak"),
                                  np.trapezoid(moved, f, axis=1) + total)


def _twin_rows(f, rng, m):
    """``m`` rows of 1-7 modes (Q 5-80) anywhere on or just beyond the grid, some of them coupled
    2-DOF spectra, one zero row and one with 1 % noise."""
    rows = []
    for _ in range(m):
        p = np.zeros(f.size)
        for _ in range(rng.integers(1, 8)):
            p += rng.uniform(0.1, 3.0) * transmissibility2(f, rng.uniform(0.9 * f[0], 1.05 * f[-1]), rng.uniform(5, 80))
        rows.append(p)
    w = f / 100.0
    rows.append(np.abs(transfer_functions(w, 0.5, 2.0, 0.03, 0.03).load) ** 2)
    rows.append(np.abs(transfer_functions(w, 0.2, 1.05, 0.01, 0.01).carrier) ** 2)
    rows.append(np.zeros(f.size))
    rows.append(rows[0] * (1.0 + 0.01 * rng.standard_normal(f.size)))
    return np.array(rows)


@pytest.mark.parametrize("n", [60, 337, 500])
def test_compiled_and_numpy_twins_agree(n):
    # the compiled twin (physics/peak_fused.py) does the numpy twin's arithmetic per row in scalar
    # loops: the same fits, acceptance, windows, end terms and band partials. Measured: they agree
    # to 6.3e-16 of the row's mean square (rounding: sums in another order); asked: 1e-12
    pytest.importorskip("numba")
    rng = np.random.default_rng(n)
    f = np.geomspace(20.0, 2000.0, n)
    rows = _twin_rows(f, rng, 120)
    psd = np.moveaxis(rows.reshape(4, -1, n), -1, 1)  # (4, F, channels): the runner's layout
    edges = np.array([[10.0, 25.0], [25.0, 31.5], [31.5, 250.0], [250.0, 251.0], [1500.0, 2500.0], [90.0, 90.0]])
    a = peak_corrections(f, psd, edges, axis=1, use_compiled=False)
    b = peak_corrections(f, psd, edges, axis=1, use_compiled=True)
    scale = np.trapezoid(psd, f, axis=1) + 1e-300
    assert np.count_nonzero(a[0]) > 0.3 * a[0].size  # the rule is exercised, not skipped
    assert np.max(np.abs(a[0] - b[0]) / scale) < 1e-12
    assert np.max(np.abs(a[1] - b[1]) / scale[:, None, :]) < 1e-12
    assert b[1].shape == (4, edges.shape[0], psd.shape[-1])
    # accepted or not alike: a correction is zero in one twin exactly where it is in the other
    np.testing.assert_array_equal(a[0] == 0.0, b[0] == 0.0)
    # any axis, a single row
    for axis, q in ((0, rows.T), (-1, rows), (-1, rows[5])):
        t_np, _ = peak_corrections(f, q, axis=axis, use_compiled=False)
        t_jit, _ = peak_corrections(f, q, axis=axis, use_compiled=True)
        np.testing.assert_allclose(t_jit, t_np, rtol=0, atol=1e-12 * np.max(np.trapezoid(q, f, axis=axis)))


def test_compiled_twin_needs_numba(monkeypatch):
    from impmob_uq.physics import spectral

    monkeypatch.setattr(spectral, "_peak_fused", None)
    f = np.geomspace(20.0, 2000.0, 10)
    with pytest.raises(InputError, match="use_compiled"):
        peak_corrections(f, np.ones(10), use_compiled=True)
    # a constant: no peak, and end terms zero but for rounding (the slope weights sum to zero)
    assert abs(peak_corrections(f, np.ones(10), use_compiled=False)[0]) < 1e-12


def test_bad_quadrature_is_rejected():
    f = np.geomspace(20.0, 2000.0, 10)
    with pytest.raises(InputError, match="quadrature.*'simpson'.*trapezoid"):
        mean_square(f, np.ones(10), quadrature="simpson")
    with pytest.raises(InputError, match="quadrature"):
        band_mean_square(f, np.ones(10), [[20, 30]], quadrature="gauss")
    from impmob_uq.physics.grid import adaptive_grid
    from impmob_uq.runner import Reduction

    with pytest.raises(InputError, match="quadrature"):
        adaptive_grid(lambda g: np.ones((g.size, 1)), 20.0, 2000.0, quadrature="simpson")
    with pytest.raises(InputError, match="quadrature"):
        Reduction(quadrature="simpson")


def test_runner_reduction_uses_the_rule_per_sample():
    from impmob_uq.paper_data import metop_like_system
    from impmob_uq.physics.spectral import octave_bands
    from impmob_uq.runner import Reduction, RunContext, reduce_psd
    from impmob_uq.solver import solve

    s = metop_like_system()
    f = np.geomspace(20.0, 2000.0, 150)
    bands = tuple(map(tuple, octave_bands(20, 2000, 3).edges_hz))
    trap = RunContext(s, (), f, Reduction(band_edges_hz=bands))
    peak = RunContext(s, (), f, Reduction(band_edges_hz=bands, quadrature="peak"))
    assert trap.fingerprint() != peak.fingerprint()
    psd = solve(s, f, check_truncation=False, include_free=True, include_modal=True).psd[None].repeat(3, axis=0)
    psd[1] *= 2.0
    r_t, _, _ = reduce_psd(trap, psd)
    r_p, b_p, _ = reduce_psd(peak, psd)
    np.testing.assert_allclose(r_p, rms(f, psd, axis=-2, quadrature="peak"), rtol=1e-13)
    sel = peak.channel_subset(peak.reduction.band_quantities)
    np.testing.assert_allclose(b_p, band_mean_square(f, psd[..., sel], bands, axis=-2, quadrature="peak"),
                               rtol=2e-6)  # float32 storage
    np.testing.assert_allclose(r_p[1], np.sqrt(2.0) * r_p[0], rtol=1e-13)  # linear in the PSD's scale
    assert not np.array_equal(r_t, r_p)
    # one sample alone: the same numbers as in its chunk
    r1, b1, _ = reduce_psd(peak, psd[2:3])
    assert np.array_equal(r1[0], r_p[2]) and np.array_equal(b1[0], b_p[2])


def _quick_text(frequency_lines):
    text = (STUDIES / "quick.toml").read_text()
    start = text.index("[frequency]")
    end = text.index("\n[", start + 1)
    return text[:start] + "[frequency]\n" + frequency_lines + text[end:]


@pytest.mark.slow
def test_study_rms_on_a_quarter_of_the_points_within_1e3_of_the_1200_point_grid():
    # quick on 300 log points with the peak rule against the trapezoid rule on the 1200
    # (whose own error is below 1e-4): nominal and Monte Carlo rms within 1e-3 (measured: 5.7e-5
    # nominal, 2.5e-4 over the 8 draws); the trapezoid rule on the same 300 points is off by 8.2e-3
    from impmob_uq.study.config import load_study
    from impmob_uq.study.run import run_study

    def run(lines):
        study = load_study(_quick_text("min_hz = 20.0\nmax_hz = 2000.0\n" + lines), base_dir=STUDIES)
        return run_study(study, n_monte_carlo=8, n_sobol=2, n_morris=2, quiet=True)

    fine = run('points = 1200\nspacing = "log"\n')
    peak = run('points = 300\nspacing = "log"\nquadrature = "peak"\n')
    assert peak.manifest["frequency_grid"]["quadrature"] == "peak"
    assert "quadrature" not in fine.manifest["frequency_grid"]
    ref = fine.table("nominal_rms")["rms"].to_numpy()
    nominal = np.abs(peak.table("nominal_rms")["rms"].to_numpy() / ref - 1).max()
    mc = np.abs(peak.runs["monte_carlo"].rms / fine.runs["monte_carlo"].rms - 1).max()
    psd = peak.table("nominal_psd")
    trap = np.abs(rms(psd["f_hz"].to_numpy(), psd.drop(columns="f_hz").to_numpy(), axis=0) / ref - 1).max()
    assert nominal < 1e-3 and mc < 1e-3 and trap > 3e-3


def test_study_key_and_an_adaptive_grid_sized_with_the_rule():
    from impmob_uq.solver import solve
    from impmob_uq.study.config import load_study

    lines = ('min_hz = 20.0\nmax_hz = 2000.0\npoints = 1000\nspacing = "adaptive"\npilot_samples = 0\n'
             'check_samples = 0\n')
    trap = load_study(_quick_text(lines), base_dir=STUDIES)
    peak = load_study(_quick_text(lines + 'quadrature = "peak"\n'), base_dir=STUDIES)
    assert trap.frequency.quadrature == "trapezoid" and peak.frequency.quadrature == "peak"
    g = peak.frequency.result
    # the nominal of quick alone: 172 points for the trapezoid rule, 144 for the peak rule
    # (benchmarks/bench_adaptive_grid.py); the estimate is the peak rule's error against the
    # trapezoid rule on a 30000-point grid (its own error below 1e-8)
    assert g.converged and g.f_hz.size < trap.frequency.result.f_hz.size
    fine = np.geomspace(20.0, 2000.0, 30000)
    kw = dict(check_truncation=False, include_free=True, include_modal=True)
    e = np.abs(rms(g.f_hz, solve(peak.system, g.f_hz, **kw).psd, axis=0, quadrature="peak")
               / rms(fine, solve(peak.system, fine, **kw).psd, axis=0) - 1).max()
    assert e <= 1e-3 and e == pytest.approx(g.rms_error, abs=2e-6)
    for spacing in ("log", "adaptive"):  # the key is allowed with any spacing; its values are checked
        with pytest.raises(InputError, match="quadrature"):
            load_study(_quick_text(lines.replace('"adaptive"', f'"{spacing}"').split("pilot")[0]
                                   + 'quadrature = "simpson"\n'), base_dir=STUDIES)
    assert load_study(_quick_text('min_hz = 20.0\nmax_hz = 2000.0\npoints = 300\nquadrature = "peak"\n'),
                      base_dir=STUDIES).frequency.quadrature == "peak"


def test_a_correction_that_would_make_a_mean_square_negative_keeps_the_trapezoid_value(monkeypatch):
    """A PSD's mean square is positive: where a misfitted peak model's correction would take it to
    zero or below, the trapezoid number is kept (elementwise), in spectral.mean_square, in
    band_mean_square and in the runner's reduction; elsewhere the correction is added."""
    import impmob_uq.physics.spectral as sp
    from impmob_uq.runner import Reduction, RunContext, reduce_psd
    from impmob_uq.runner import reduction as red

    assert np.array_equal(sp.corrected_mean_square([2.0, 2.0, 2.0], [-0.5, -2.0, -3.0]), [1.5, 2.0, 2.0])
    f = np.geomspace(20.0, 2000.0, 60)
    psd = np.stack([transmissibility2(f, 200.0, 50.0), transmissibility2(f, 300.0, 50.0)], axis=-1)  # (F, 2)
    trap = np.trapezoid(psd, f, axis=0)

    def fake(f_hz, p, edges_hz=None, axis=-1, **_):  # channel 0 over-corrected to below zero, channel 1 by -1 %
        shape = list(np.moveaxis(np.asarray(p), axis, -1).shape[:-1])
        total = np.broadcast_to(np.array([-2.0, -0.01]) * trap, shape).copy()
        bands = None if edges_hz is None else np.zeros(shape[:-1] + [len(edges_hz), shape[-1]])
        return total, bands

    monkeypatch.setattr(sp, "peak_corrections", fake)
    monkeypatch.setattr(red, "peak_corrections", fake)
    np.testing.assert_allclose(sp.mean_square(f, psd, axis=0, quadrature="peak"), [trap[0], 0.99 * trap[1]], rtol=1e-15)
    ctx = RunContext(None, (), f, Reduction(quadrature="peak"))
    r, _, _ = reduce_psd(ctx, psd[None])
    np.testing.assert_allclose(r[0] ** 2, [trap[0], 0.99 * trap[1]], rtol=1e-13)
