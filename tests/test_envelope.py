"""Breakpoint envelopes: feasibility, limits, exact rms, reproduction of specs, excess on peaks."""

import math
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.levels.envelope import EnvelopeOptions, envelope_spec, max_hold_smooth
from impmob_uq.levels.spec import BreakpointSpec, gevs_component_qualification

F_GRID = np.geomspace(20.0, 2000.0, 400)


def _exact_grms_from_table(spec):
    """Sum of NASA-HDBK-7005 segment areas (p2 f2 - p1 f1)/(s + 1), written out independently."""
    total = 0.0
    for (f1, f2), (p1, p2) in zip(
        zip(spec.frequency_hz[:-1], spec.frequency_hz[1:]), zip(spec.asd[:-1], spec.asd[1:])
    ):
        s = math.log(p2 / p1) / math.log(f2 / f1)
        total += p1 * f1 * math.log(f2 / f1) if abs(s + 1) < 1e-12 else (p2 * f2 - p1 * f1) / (s + 1)
    return math.sqrt(total)


def _peaky_response(q=10.0, fn=300.0):
    """|paper Eq. 2|^2 times the GEVS input: an SDOF-like response with a Q^2 = 100 peak."""
    r = F_GRID / fn
    h2 = (1 + (r / q) ** 2) / ((1 - r**2) ** 2 + (r / q) ** 2)
    return h2 * gevs_component_qualification().asd_at(F_GRID)


@pytest.fixture(scope="module")
def gevs_envelope():
    stat = gevs_component_qualification().asd_at(F_GRID)
    return stat, *envelope_spec(F_GRID, stat)


@pytest.fixture(scope="module")
def peaky_envelope():
    stat = _peaky_response()
    return stat, *envelope_spec(F_GRID, stat, EnvelopeOptions(max_breakpoints=8))


def test_envelope_of_a_breakpoint_spec_reproduces_it(gevs_envelope):
    stat, spec, report = gevs_envelope
    assert np.all(spec.asd_at(F_GRID) >= stat)  # exactly, in floating point
    # the grid misses 50 and 800 Hz; the search sees the input rounded to 20 bits, and on this
    # piecewise-straight input the corners land within 3 % (measured: 48.64 Hz, and the 800 Hz
    # corner cut in two at 831.9 and 842.3 Hz); without the input rounding the bounded search
    # finds 49.995 and 800.16 Hz (excess 4.5e-5)
    assert report.n_breakpoints in (4, 5)
    assert spec.frequency_hz[1] == pytest.approx(50.0, rel=0.03)
    np.testing.assert_allclose(spec.asd_at([20, 100, 790, 2000]),
                               gevs_component_qualification().asd_at([20, 100, 790, 2000]), rtol=2e-2)
    # measured: excess 9.1e-4 in grms (on the grid); brief: < 1 %
    assert 0.0 <= report.excess_grms_ratio < 1e-3
    # the short cut segment at the 800 Hz corner is steep (24.8 dB/oct), within the limit
    assert report.max_abs_slope_db_oct <= 25.0


def test_peaky_response_envelope_feasible_within_limits_and_exact(peaky_envelope):
    stat, spec, report = peaky_envelope
    assert np.all(spec.asd_at(F_GRID) >= stat)  # never below, at every grid frequency
    assert 2 <= report.n_breakpoints <= 8
    slopes = spec.slopes_db_per_octave()
    assert np.all(slopes >= -25.0) and np.all(slopes <= 25.0)
    assert report.max_abs_slope_db_oct == pytest.approx(np.max(np.abs(slopes)), rel=1e-15)
    # report rms = exact integral of the breakpoint table
    assert report.envelope_grms == pytest.approx(_exact_grms_from_table(spec), rel=1e-12)
    # the statistic is a computed spectrum on the grid: trapezoid rule (physics.spectral)
    assert report.statistic_grms == pytest.approx(math.sqrt(np.trapezoid(stat, F_GRID)), rel=1e-15)
    # excess: the envelope sampled on the grid against the statistic, by the same rule
    on_grid = math.sqrt(np.trapezoid(spec.asd_at(F_GRID), F_GRID))
    assert report.excess_grms_ratio == pytest.approx(on_grid / report.statistic_grms - 1, rel=1e-12)
    # the convex solve was feasible up to the search's rounding of the grid: a grid frequency moves
    # by <= 2**-21 relative (6.9e-7 oct, 1.7e-5 dB on a 25 dB/oct slope), the statistic by
    # <= 2**-21 (2.1e-6 dB); measured 9.3e-6 dB (1e-6 bound when only the statistic was rounded)
    assert report.lift_db < 2e-5


def test_peaky_response_excess_is_modest(peaky_envelope):
    stat, spec, report = peaky_envelope
    # Q = 10 at 300 Hz: the peak is 20 dB above its flanks but only 0.14 octave wide, while a
    # 25 dB/oct slope needs 0.8 octave to climb 20 dB: the excess is set by the slope limit.
    # Measured 29.6 % in grms (69 % in mean square); 12 random multi-starts of the continuous
    # breakpoint optimisation found no better 5-breakpoint envelope than 29.96 %, within 0.02 %
    # of what the dynamic programme finds. Bound slightly above the measured value.
    assert report.excess_grms_ratio < 0.30
    # the envelope peaks at the resonance (a triangle with both slopes at the limit)
    top = int(np.argmax(spec.asd))
    assert spec.frequency_hz[top] == pytest.approx(300.0, rel=0.01)
    # at the limits, less the rounding of levels and frequencies to 5 digits (measured 24.9976 and
    # -24.99986 dB/oct)
    np.testing.assert_allclose(spec.slopes_db_per_octave()[top - 1 : top + 1], [25.0, -25.0], atol=5e-3)
    # a flat line at the peak, the crudest envelope, has an excess of 549 % in grms (5.487 with
    # the statistic's rms by the trapezoid rule on this 60-points-per-octave grid, 5.494 with the
    # log-log integral: the rules differ by 0.1 % in rms on this sharp, coarsely sampled peak)
    flat = math.sqrt(stat.max() * (F_GRID[-1] - F_GRID[0])) / report.statistic_grms - 1
    assert flat == pytest.approx(5.487, abs=1e-3)


def test_steeper_slopes_allowed_give_less_excess():
    stat = _peaky_response()
    _, loose = envelope_spec(F_GRID, stat, EnvelopeOptions(min_slope_db_oct=-60, max_slope_db_oct=60))
    _, tight = envelope_spec(F_GRID, stat, EnvelopeOptions(min_slope_db_oct=-12, max_slope_db_oct=12))
    # measured 3.81 % (60 dB/oct) and 86.6 % (12 dB/oct) against 29.6 % at 25 dB/oct: the
    # excess is governed by how fast the envelope may climb onto the 0.14-octave-wide peak
    assert loose.excess_grms_ratio < 0.039
    assert 0.8 < tight.excess_grms_ratio < 0.87
    assert tight.max_abs_slope_db_oct <= 12.0


def test_asymmetric_slope_limits_are_respected():
    stat = _peaky_response()
    spec, report = envelope_spec(F_GRID, stat, EnvelopeOptions(max_breakpoints=6, min_slope_db_oct=-9,
                                                                 max_slope_db_oct=15))
    slopes = spec.slopes_db_per_octave()
    assert np.all(slopes >= -9.0) and np.all(slopes <= 15.0)
    assert np.all(spec.asd_at(F_GRID) >= stat)
    assert report.n_breakpoints <= 6


def test_two_breakpoints_reproduce_a_power_law():
    # a -3 dB/oct line is its own best single-segment envelope
    stat = 0.1 * (F_GRID / 20.0) ** -1.0
    spec, report = envelope_spec(F_GRID, stat, EnvelopeOptions(max_breakpoints=2))
    np.testing.assert_array_equal(spec.frequency_hz, [20.0, 2000.0])
    # 0.1 and 0.001 to one 5-digit step: the rounded line is a few ulps below 0.1 (f/20)**-1 at
    # some grid points, so the levels are raised one step (0.10001, 0.0010001)
    np.testing.assert_allclose(spec.asd, [0.1, 0.001], rtol=1.01e-4)
    assert np.all(spec.asd_at(F_GRID) >= stat)
    assert report.excess_grms_ratio < 1.01e-4


def test_smoothing_envelopes_the_max_hold():
    stat = _peaky_response()
    smooth = max_hold_smooth(F_GRID, stat, 1 / 6)
    assert np.all(smooth >= stat)
    # the max-hold over +-1/12 octave of the peak at 300 Hz keeps the peak value around it
    near = np.abs(np.log2(F_GRID / 300.0)) < 1 / 12 - 0.01
    np.testing.assert_array_equal(smooth[near], stat.max())
    spec, report = envelope_spec(F_GRID, stat, EnvelopeOptions(smoothing_octave=1 / 6))
    assert np.all(spec.asd_at(F_GRID) >= smooth)
    assert report.smoothing_octave == pytest.approx(1 / 6)
    # measured 55.7 %: smoothing widens the peak that must be covered
    assert 0.30 < report.excess_grms_ratio < 0.56


def test_force_unit_passes_through():
    stat = 1e3 * gevs_component_qualification().asd_at(F_GRID)
    spec, _ = envelope_spec(F_GRID, stat, unit="N^2/Hz", name="force envelope")
    assert isinstance(spec, BreakpointSpec)
    assert spec.unit == "N^2/Hz" and spec.name == "force envelope"


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"max_breakpoints": 1}, "max_breakpoints"),
        ({"min_slope_db_oct": 10, "max_slope_db_oct": -10}, "min_slope_db_oct"),
        ({"n_candidates": 1}, "n_candidates"),
    ],
)
def test_bad_options_raise(kwargs, field):
    with pytest.raises(InputError, match=field):
        EnvelopeOptions(**kwargs)


def test_bad_statistic_raises():
    with pytest.raises(InputError, match="statistic"):
        envelope_spec(F_GRID, np.zeros_like(F_GRID))
    with pytest.raises(ShapeError, match="statistic"):
        envelope_spec(F_GRID, np.ones(3))


# ---------------------------------------------------------------------------------------------
# reproducibility (issue 10, defect 8): last-bit differences of the input, same envelope
# ---------------------------------------------------------------------------------------------
def _three_mode_response(q=15.0):
    """Three base-excited SDOF peaks (|Eq. 2|^2 at 90, 223 and 610 Hz) times the GEVS input."""
    total = 0.0
    for fn, weight in ((90.0, 1.0), (223.0, 0.5), (610.0, 0.3)):
        r = F_GRID / fn
        total = total + weight * (1 + (r / q) ** 2) / ((1 - r**2) ** 2 + (r / q) ** 2)
    return total * gevs_component_qualification().asd_at(F_GRID)


@pytest.mark.slow
@pytest.mark.parametrize("smoothing", [None, 1 / 6])
@pytest.mark.parametrize("make", [_three_mode_response, _peaky_response])
def test_envelope_is_bit_identical_under_last_bit_noise(make, smoothing):
    # The nominal PSD computed on two machines differs in its last bits (another BLAS); the
    # HRS blanket envelope moved from 43.4187 to 43.4175 grms and a breakpoint from 223.255 to
    # 223.175 Hz. Before the fix, relative noise of 1e-13 changed every envelope here (breakpoints
    # by ~1e-11 .. 1e-12 relative, measured). The search now sees the input rounded to 20 bits
    # (a value crosses a rounding step with probability ~1e-7 per point at this noise) and the
    # breakpoints found are rounded: the envelope must not change by a single bit.
    stat = make()
    options = EnvelopeOptions(smoothing_octave=smoothing)
    base, base_report = envelope_spec(F_GRID, stat, options)
    for seed in range(4):
        noisy = stat * (1.0 + 1e-13 * np.random.default_rng(seed).standard_normal(stat.size))
        spec, report = envelope_spec(F_GRID, noisy, options)
        np.testing.assert_array_equal(spec.frequency_hz, base.frequency_hz)
        np.testing.assert_array_equal(spec.asd, base.asd)
        assert report.envelope_grms == base_report.envelope_grms
        assert np.all(spec.asd_at(F_GRID) >= noisy)  # on or above its own input, exactly


def test_refined_breakpoint_follows_the_shape_of_the_area_not_its_round_off():
    # The refinement keeps a lattice (2**-10 oct) or grid point chosen from the bounded search's
    # answer x0, which round-off moves anywhere within the search's 2e-3 oct tolerance; with 1e-11
    # relative noise on every area value (the level solver's is <= 3e-11) the choice must not move.
    from impmob_uq.levels.envelope import _lattice_min

    grid = np.array([1.25, 1.3017, 1.7])  # grid points [oct], not on the lattice
    vertex = lambda x: 1.0 + abs(x - 1.3017)  # a kink at a grid point (a breakpoint on a peak's vertex)
    flat = lambda x: 1.0 + max(0.0, 1.2 - x, x - 1.6)  # a flat stretch over 1.2..1.6 oct
    for area, centre, expected in ((vertex, 1.3017, 1.3017), (flat, 1.4, None)):
        kept = set()
        for seed in range(20):
            rng = np.random.default_rng(seed)
            noisy = lambda x, area=area, rng=rng: area(x) * (1.0 + 1e-11 * rng.standard_normal())
            spread = 2e-3 if expected else 0.19  # anywhere near the kink / on the flat stretch
            kept.add(_lattice_min(noisy, centre + rng.uniform(-spread, spread), 1.0, 2.0, grid)[0])
        assert len(kept) == 1
        x = kept.pop()
        if expected:
            assert x == expected  # the grid point itself, exactly
        else:  # the middle of the flat run (1.4 oct, to a lattice step)
            assert abs(x - 1.4) <= 2.0**-10


_MOVED = Path(__file__).parent / "data" / "envelope" / "bus_bdf_x_moved.csv"


def _moved_case(column):
    """Grid and statistic of a bus_bdf x envelope that moved when a kernel change moved every
    transfer function by ~1e-13 (tests/data/envelope/README.md)."""
    data = np.loadtxt(_MOVED, delimiter=",", skiprows=1)
    return data[:, 0], data[:, column]


@pytest.mark.slow
@pytest.mark.parametrize("column", [1, 2], ids=["XPDR_force_P95_50", "OBC_bare_carrier_nominal"])
def test_bus_bdf_envelopes_are_bit_identical_under_noise_of_grid_and_statistic(column):
    # results/bus_bdf/x after a kernel change that moved every transfer function by ~1e-13: the
    # XPDR force limit 1813.09 -> 1814.1 N rms (6 -> 5 breakpoints), OBC blanket +3 dB
    # 23.2658 -> 23.267 grms, while every statistic was unchanged at written precision. Cause:
    # the adaptive grid moved in its last bits, and the search saw the grid unrounded; and the
    # bounded (Brent) search's answer follows its comparisons, which round-off anywhere decides
    # (the same input gave another envelope in another process for 15 of bus_bdf's 72). Before
    # the fix 4 and 10 of these 2 x 20 runs changed the spec (rms by up to 8.6e-4), and so did
    # two BLAS threads for OBC (measured). Now
    # the grid is rounded like the statistic and a refined breakpoint is a lattice point chosen
    # with a tolerance far above round-off: 1e-12 relative noise on both must not change a bit
    # (a value crosses a 20-bit rounding step with probability ~6e-7 at this noise).
    from threadpoolctl import threadpool_limits

    f, stat = _moved_case(column)
    options = EnvelopeOptions(smoothing_octave=1 / 6)  # the study's [levels] settings
    with threadpool_limits(1):
        base, _ = envelope_spec(f, stat, options)
    with threadpool_limits(2):  # another BLAS rounding of the solver's sums: the same envelope
        spec, _ = envelope_spec(f, stat, options)
    np.testing.assert_array_equal(spec.frequency_hz, base.frequency_hz)
    np.testing.assert_array_equal(spec.asd, base.asd)
    for seed in range(20):
        rng = np.random.default_rng(seed)
        noisy_f = f * (1.0 + 1e-12 * rng.standard_normal(f.size))
        noisy_f[0], noisy_f[-1] = f[0], f[-1]  # the analysis range is exact by construction
        noisy = stat * (1.0 + 1e-12 * rng.standard_normal(f.size))
        with threadpool_limits(1):
            spec, _ = envelope_spec(noisy_f, noisy, options)
        np.testing.assert_array_equal(spec.frequency_hz, base.frequency_hz)
        np.testing.assert_array_equal(spec.asd, base.asd)
        assert np.all(spec.asd_at(noisy_f) >= max_hold_smooth(noisy_f, noisy, 1 / 6))


@pytest.mark.parametrize("make", [_three_mode_response, _peaky_response, lambda: 1e3 * _peaky_response()])
def test_rounded_envelope_still_envelopes_within_limits(make):
    stat = make()
    spec, report = envelope_spec(F_GRID, stat, EnvelopeOptions(smoothing_octave=None))
    assert np.all(spec.asd_at(F_GRID) >= stat)  # everywhere on the grid, in floating point
    slopes = spec.slopes_db_per_octave()
    assert np.all(slopes >= -25.0) and np.all(slopes <= 25.0)
    # round numbers: interior breakpoints of 5 significant digits, levels of 5
    for v in spec.frequency_hz[1:-1]:
        assert float(f"{v:.4e}") == v
    for v in spec.asd:
        assert float(f"{v:.4e}") == v
    # the rounding costs little: against the unrounded search (same input), measured < 2e-5
    raw, _ = envelope_spec(F_GRID, stat, EnvelopeOptions(input_bits=None, frequency_digits=None,
                                                         level_digits=None))
    assert spec.grms() == pytest.approx(raw.grms(), rel=1e-4)


def test_envelope_options_are_validated():
    assert EnvelopeOptions().max_breakpoints == 8
    for kwargs, field in [({"smoothing_octave": 0.0}, "smoothing_octave"), ({"input_bits": 60}, "input_bits"),
                          ({"level_digits": 2}, "level_digits"), ({"refine": "yes"}, "refine"),
                          ({"max_slope_db_oct": float("nan")}, "max_slope_db_oct"),
                          ({"max_breakpoints": 8.5}, "max_breakpoints")]:
        with pytest.raises(InputError, match=field):
            EnvelopeOptions(**kwargs)
    with pytest.raises(InputError, match="envelope"):
        envelope_spec(F_GRID, np.ones_like(F_GRID), {"max_breakpoints": 4})


# ---------------------------------------------------------------------------------------------
# the price of the envelope: excess, exhaustive-search oracle, trade table, notched table
# ---------------------------------------------------------------------------------------------
def _least_area_levels(f, s, fb, smax):
    """Oracle for fixed breakpoints fb (a subset of the grid f): the lowest-mean-square levels on
    or above s at every grid point with |slope| <= smax, by SLSQP on the exact log-log area
    (BreakpointSpec.mean_square), started from a flat line at the peak: independent of the
    envelope module's LP/hull machinery."""
    from scipy.optimize import minimize

    lf, lb = np.log2(f), np.log2(fb)
    target = 10 * np.log10(s)

    def spec(y):
        return BreakpointSpec(fb, 10 ** (y / 10))

    def above(y):
        return np.interp(lf, lb, y) - target

    def slopes(y):
        d = np.diff(y) / np.diff(lb)
        return np.concatenate([smax - d, smax + d])

    y0 = np.full(fb.size, target.max() + 0.1)
    res = minimize(lambda y: spec(y).mean_square() / spec(y0).mean_square(), y0, method="SLSQP",
                   constraints=[{"type": "ineq", "fun": above}, {"type": "ineq", "fun": slopes}],
                   options={"maxiter": 500, "ftol": 1e-12})
    y = res.x + max(0.0, -above(res.x).min())
    return spec(y).mean_square()


def test_envelope_never_worse_than_exhaustive_search_over_grid_subsets():
    # a 13-point peaky statistic, at most 4 breakpoints at +-25 dB/oct: every subset of <= 2
    # interior grid points (67 subsets) with its least-area levels; the envelope (continuous
    # refinement, rounded to 5 digits) must not add more mean square than the best subset
    import itertools

    f = np.geomspace(20, 2000, 13)
    s = 0.01 * (1 + 8 / np.sqrt((1 - (f / 250) ** 2) ** 2 + (f / 250 / 10) ** 2))
    best = math.inf
    for k in range(0, 3):
        for inner in itertools.combinations(range(1, 12), k):
            idx = [0, *inner, 12]
            best = min(best, _least_area_levels(f, s, f[idx], 25.0))
    spec, _ = envelope_spec(f, s, EnvelopeOptions(max_breakpoints=4))
    assert np.all(spec.asd_at(f) >= s)
    assert spec.mean_square() <= best * (1 + 1e-3)


def test_envelope_excess_values_and_exact_grms():
    from impmob_uq.levels.excess import envelope_excess

    f = np.geomspace(20, 2000, 201)
    stat = np.full_like(f, 0.01)
    spec = BreakpointSpec([20, 2000], [0.04, 0.04])  # flat, 6.02 dB above a flat statistic
    e = envelope_excess(f, stat, spec)
    # exact rms of a flat 0.04 g^2/Hz over 1980 Hz = sqrt(79.2) = 8.8994 g; the statistic's is half
    assert e["spec_rms"] == pytest.approx(math.sqrt(0.04 * 1980), rel=1e-12)
    assert e["statistic_rms"] == pytest.approx(math.sqrt(0.01 * 1980), rel=1e-12)
    assert e["excess_rms_db"] == pytest.approx(20 * math.log10(2), rel=1e-12)
    assert e["max_excess_db"] == pytest.approx(10 * math.log10(4), rel=1e-12)
    assert e["min_excess_db"] == pytest.approx(10 * math.log10(4), rel=1e-12)


def test_trade_table_marks_the_choice_and_the_best():
    from impmob_uq.levels.excess import trade_table

    f = np.geomspace(20, 2000, 60)
    s = 0.01 * (1 + 10 / np.sqrt((1 - (f / 300) ** 2) ** 2 + (f / 300 / 20) ** 2))
    tr = trade_table(f, s, EnvelopeOptions(max_breakpoints=6), breakpoints=(3, 6), slopes_db_oct=(12, 25))
    assert len(tr) == 4 and tr["chosen"].sum() == 1 and tr["best"].sum() == 1
    chosen = tr[tr["chosen"]].iloc[0]
    assert (chosen["max_breakpoints"], chosen["slope_limit_db_oct"]) == (6, 25.0)
    assert tr.loc[tr["best"], "excess_rms_db"].iloc[0] == tr["excess_rms_db"].min()
    assert np.all(tr["excess_rms_db"] >= 0)
    # the study's own asymmetric limits are not on the grid: added as one more row
    tr2 = trade_table(f, s, EnvelopeOptions(max_breakpoints=3, min_slope_db_oct=-30, max_slope_db_oct=20),
                      breakpoints=(3,), slopes_db_oct=(12,))
    assert len(tr2) == 2 and bool(tr2["chosen"].iloc[-1])
    with pytest.raises(InputError, match="breakpoints"):
        trade_table(f, s, breakpoints=(1,))


def test_notched_table_equals_the_force_limit_at_the_notches():
    # SDOF unit m = 2 kg, f0 = 100 Hz, Q = 10 on a flat 0.04 g^2/Hz spec, force limit C^2 = 2:
    # S_FF = 2 m^2 g0^2 S_AA; the notched input is S_FF / (|M~|^2 g0^2) = 2 m^2 S_AA / |M~|^2 where
    # |M~| = m |T| > m sqrt(2), i.e. near the resonance (hand formula, not the force-limit code)
    from impmob_uq.levels.excess import notched_breakpoint_table

    f = np.geomspace(20, 2000, 300)
    r, zeta, m = f / 100.0, 0.05, 2.0
    t2 = (1 + (2 * zeta * r) ** 2) / ((1 - r**2) ** 2 + (2 * zeta * r) ** 2)
    spec = BreakpointSpec([20, 2000], [0.04, 0.04])
    limit = 2 * m**2 * 0.04 / (m**2 * t2)
    notched = np.minimum(0.04, limit)
    table = notched_breakpoint_table(spec, f, notched)
    rows = table[table["in_notch"]]
    assert len(rows) > 5
    lim_at = 2 * 0.04 / np.interp(rows["frequency_hz"], f, t2)
    np.testing.assert_allclose(rows["asd"], lim_at, rtol=1e-12)
    np.testing.assert_allclose(rows["notch_depth_db"], 10 * np.log10(0.04 / lim_at), rtol=1e-10)
    # read as a breakpoint spec it follows the notched input at every grid point
    as_spec = BreakpointSpec(table["frequency_hz"], table["asd"])
    np.testing.assert_allclose(as_spec.asd_at(f), notched, rtol=1e-12)
    assert table.attrs["unnotched_grms"] == pytest.approx(math.sqrt(0.04 * 1980), rel=1e-12)
    assert table.attrs["grms"] == pytest.approx(as_spec.grms(), rel=1e-15)
    assert table.attrs["grms"] < table.attrs["unnotched_grms"]
    with pytest.raises(InputError, match="notched_asd"):
        notched_breakpoint_table(spec, f, notched * 2)
