"""Per-sample frequencies in the solver's numpy path and the per-sample refinement of the rms
(impmob_uq.physics.refine, ``[frequency] refine_points``; issue 15 item 3)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from models import scattered_metop

from impmob_uq.errors import InputError
from impmob_uq.physics.refine import (
    bisection_points,
    interval_errors,
    merge_grids,
    refine,
    union_mean_square,
)
from impmob_uq.physics.spectral import mean_square
from impmob_uq.runner import Reduction, RunContext, run_design
from impmob_uq.solver import solve
from impmob_uq.study.config import StudyError, load_study
from impmob_uq.uq.apply import bind

QUICK = Path(__file__).resolve().parents[1] / "studies" / "quick.toml"


def _rows(n_samples, n_points, seed=1, lo=20.0, hi=2000.0):
    return np.sort(np.random.default_rng(seed).uniform(lo, hi, (n_samples, n_points)), axis=-1)


# ----------------------------------------------------------------------------- per-sample solve
@pytest.mark.parametrize("solve_space", ["interface", "modal"])
def test_per_sample_frequencies_equal_a_loop_of_single_grid_solves(solve_space):
    # sample i of one (S, E) solve == sample i of the batch solved on row i alone (the numpy
    # path and the compiled kernel of the common-grid solve): same arithmetic, 0 measured
    b = scattered_metop(5, 3)
    f = _rows(5, 37)
    scale = np.arange(1.0, 6.0)
    r = solve(b, f, check_truncation=False, solve_space=solve_space, psd_scale=scale, mean_square_weights=f * 0 + 0.5)
    assert r.psd.shape == (5, 37, r.psd.shape[-1])
    for i in range(5):
        for compiled in (False, None):
            one = solve(b, f[i], check_truncation=False, solve_space=solve_space, use_compiled=compiled,
                        psd_scale=scale)
            np.testing.assert_allclose(r.psd[i], one.psd[i], rtol=1e-12, atol=1e-12 * one.psd[i].max())
        np.testing.assert_allclose(r.mean_square[i], 0.5 * one.psd[i].sum(axis=0), rtol=1e-12)


def test_per_sample_frequencies_hysteretic_damped_residual_and_a_unit_on_feet():
    # the hysteretic carrier with the damped residual (a per-sample factor r(omega)) and one unit on
    # a rigid attachment (the constrained form): still a loop of single solves to 1e-12
    from impmob_uq.model import EquipmentUnit

    b = scattered_metop(3, 5)
    car = replace(b.carrier, damping_model="hysteretic", damping=np.full(b.carrier.n_modes, 0.04))
    b = replace(b, carrier=car, damped_residual=True)
    f = _rows(3, 19, seed=2)
    r = solve(b, f, check_truncation=False)
    for i in range(3):
        np.testing.assert_allclose(r.psd[i], solve(b, f[i], check_truncation=False, use_compiled=False).psd[i],
                                   rtol=1e-12, atol=0)
    assert isinstance(b.units[0], EquipmentUnit)


def test_per_sample_frequencies_with_a_measured_unit():
    # a measured apparent mass is interpolated at each sample's own points
    from impmob_uq.equipment.measured import MeasuredUnit

    b = scattered_metop(3, 7)
    u0 = b.units[0]
    f_meas = np.geomspace(1.0, 3000.0, 400)
    m = np.asarray(replace(u0, natural_frequency_hz=u0.natural_frequency_hz[0]).apparent_mass_matrix(2 * np.pi * f_meas))
    meas = MeasuredUnit(u0.name, tuple(u0.interface_dofs), f_meas, m)
    b = replace(b, units=(meas,) + tuple(b.units[1:]))
    f = _rows(3, 23, seed=3)
    r = solve(b, f, check_truncation=False)
    for i in range(3):
        np.testing.assert_allclose(r.psd[i], solve(b, f[i], check_truncation=False).psd[i], rtol=1e-12, atol=0)


def test_per_sample_frequencies_bad_input():
    b = scattered_metop(3, 3)
    with pytest.raises(InputError, match=r"per-sample shape \(4, 5\).*broadcast with the system's batch shape \(3,\)"):
        solve(b, _rows(4, 5), check_truncation=False)
    bad = _rows(3, 5)
    bad[1, 2] = -1.0
    with pytest.raises(InputError, match="value -1.0; expected finite frequencies > 0 Hz"):
        solve(b, bad, check_truncation=False)
    with pytest.raises(InputError, match=r"mean_square_weights has shape \(5,\); expected \(3, 5\)"):
        solve(b, _rows(3, 5), check_truncation=False, mean_square_weights=np.ones(5))


@pytest.mark.slow  # ~4 s: the acoustic study's field on 3 samples, twice
def test_refined_acoustic_run_equals_single_grid_solves_on_each_samples_union_grid():
    # the shipped acoustic study (diffuse field + base input; a sound speed, an acoustic level and
    # a base level per sample) with [frequency] refine_points = 12 on a 60-point common grid,
    # peak rule: each sample's refined rms from run_design equals the rule applied to that sample
    # solved alone on the 1-D sorted union of the common grid and its 12 points (the midpoints of
    # its own worst intervals, bisection_points on its common-grid PSDs): the acoustic path on
    # per-sample frequencies is the same arithmetic (tests/test_refine_acoustic.py), so to 1e-10
    from impmob_uq.uq.apply import apply_samples

    st = load_study(Path(__file__).resolve().parents[1] / "studies" / "metop_panel_acoustic.toml")
    assert any(s.kind == "acoustic" for s in st.system.excitation.sources)
    f = np.geomspace(st.frequency.min_hz, st.frequency.max_hz, 60)
    ctx = RunContext(st.system, st.bindings(), f, Reduction(quadrature="peak", refine_points=12))
    values = st.space.transform(np.random.default_rng(4).random((3, st.space.dimension)))
    got = run_design(ctx, values, chunk_size=3, n_jobs=1, progress=False)
    assert got.rms.shape == (3, len(ctx.channels.names)) and np.all(np.isfinite(got.rms))
    red = ctx.reduction
    for i in range(3):
        one, scale = apply_samples(st.system, ctx.bindings, values[i:i + 1])
        kw = {"include_free": red.include_free, "include_modal": red.include_modal, "check_truncation": False,
              "psd_scale": scale}
        own = bisection_points(f, solve(one, f, **kw).psd, 12)[0]
        fu = np.sort(np.concatenate([f, own]))
        ms = union_mean_square(fu[None], solve(one, fu, **kw).psd, "peak")
        np.testing.assert_allclose(got.rms[i], np.sqrt(ms[0]), rtol=1e-10)
    off = run_design(RunContext(st.system, st.bindings(), f, Reduction(quadrature="peak")), values, chunk_size=3,
                     n_jobs=1, progress=False)
    assert not np.allclose(off.rms, got.rms, rtol=1e-6)  # the 12 points move the rms


# ----------------------------------------------------------------------------- refinement
def test_bisection_points_are_midpoints_of_the_worst_intervals():
    # one channel, 1 everywhere but 50 at f = 6 on the grid 1..10: the quadratics through three
    # points differ from the trapezoid rule by 49/24 on the intervals 5-6 and 6-7 (the mean of
    # 1 + 24.5 * 5/6 and 50 - 49/3 against 25.5) and 4-5, 7-8 (the mean of 1 and 1 - 24.5/6
    # against 1), 0 elsewhere; relative to the trapezoid mean square 9 + 49 = 58
    f = np.arange(1.0, 11.0)
    p = np.ones((1, 10, 1))
    p[0, 5, 0] = 50.0
    expected = np.zeros(9)
    expected[3:7] = 49 / 24 / 58
    np.testing.assert_allclose(interval_errors(f, p)[0], expected, rtol=1e-12, atol=1e-15)
    # SPREAD = 1: intervals 2 and 7 rank with their neighbours: 6 points at the midpoints of 2..7
    np.testing.assert_allclose(bisection_points(f, p, 6), [[3.5, 4.5, 5.5, 6.5, 7.5, 8.5]], rtol=1e-15)
    # more points than the 9 intervals: each once, the two first-ranked (2, 3) in thirds
    pts = bisection_points(f, p, 11)[0]
    np.testing.assert_allclose(pts, [1.5, 2.5, 3 + 1 / 3, 3 + 2 / 3, 4 + 1 / 3, 4 + 2 / 3, 5.5, 6.5, 7.5, 8.5, 9.5],
                               rtol=1e-15)


def test_union_quadrature_is_the_trapezoid_rule_on_the_merged_grid():
    # psd = f**2 on [1, 3] sampled at 1, 2, 3 plus own points 1.5 and 2.5: the trapezoid sum on
    # 1, 1.5, ..., 3 is 26/3 + (h**2 / 12) * (3 - 1) * 2 = 8.6667 + 0.0833 = 8.75
    fu, pu = merge_grids(np.array([1.0, 2.0, 3.0]), np.array([[[1.0], [4.0], [9.0]]]), np.array([[2.5, 1.5]]),
                         np.array([[[6.25], [2.25]]]))
    np.testing.assert_array_equal(fu, [[1.0, 1.5, 2.0, 2.5, 3.0]])
    assert union_mean_square(fu, pu)[0, 0] == pytest.approx(8.75, rel=1e-15)


@pytest.mark.slow
def test_refined_rms_on_a_coarse_grid_matches_a_fine_grid():
    # MetOp-like batch (4 scattered samples, 1 + 21 carrier modes at 2 % damping, 8 units): a
    # 200-point log grid with the peak rule misses the 40000-point trapezoid rms by 3.0e-2
    # (largest over samples and channels); with 100 points of each sample's own it is 4.8e-4
    b = scattered_metop(4, 11)
    fine = np.geomspace(20, 2000, 40000)
    ref = np.trapezoid(solve(b, fine, check_truncation=False).psd, fine, axis=-2)
    f = np.geomspace(20, 2000, 200)
    p = solve(b, f, check_truncation=False).psd
    coarse = np.abs(np.sqrt(mean_square(f, p, axis=-2, quadrature="peak") / ref) - 1).max()
    ms, fu = refine(f, p, lambda fe: solve(b, fe, check_truncation=False).psd, 100, quadrature="peak")
    refined = np.abs(np.sqrt(ms / ref) - 1).max()
    assert coarse > 1e-2  # measured 3.04e-2
    assert refined < 1e-3  # measured 4.8e-4
    assert fu.shape == (4, 300) and np.all(np.diff(fu, axis=-1) > 0)


# ----------------------------------------------------------------------------- runner and keys
F = np.geomspace(20, 2000, 150)


def _ctx(refine_points, quadrature="peak"):
    from impmob_uq.paper_data import metop_like_system

    s = metop_like_system()
    b = bind(s, ["k", "MEPED.f1", "level"], ["carrier.stiffness", "unit:MEPED.frequency[1]", "excitation.level"],
             ["factor", "factor", "offset_db"])
    return RunContext(s, b, F, Reduction(quadrature=quadrature, refine_points=refine_points))


def _values(n=12, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.8, 1.2, n), rng.uniform(0.9, 1.1, n), rng.uniform(-1, 1, n)])


@pytest.mark.slow
def test_runner_refined_rms_does_not_depend_on_chunks_and_equals_a_direct_refine():
    from impmob_uq.uq.apply import apply_samples

    v = _values()
    a = run_design(_ctx(40), v, chunk_size=5, n_jobs=1, progress=False)
    b = run_design(_ctx(40), v, chunk_size=12, n_jobs=1, progress=False)
    np.testing.assert_array_equal(a.rms, b.rms)  # per-sample work only: bit for bit
    sysb, scale = apply_samples(_ctx(40).system, _ctx(40).bindings, v[3:4])
    kw = {"check_truncation": False, "psd_scale": scale}
    p = solve(sysb, F, **kw).psd
    ms = refine(F, p, lambda fe: solve(sysb, fe, **kw).psd, 40, quadrature="peak")[0]
    np.testing.assert_allclose(a.rms[3], np.sqrt(ms[0]), rtol=1e-12)
    off = run_design(_ctx(0), v[:4], chunk_size=4, n_jobs=1, progress=False)
    assert not np.array_equal(off.rms, a.rms[:4])  # the refinement changes the rms
    assert _ctx(40).fingerprint() != _ctx(0).fingerprint()


@pytest.mark.parametrize("value", [-1, 1.5, '"10"', "true"])
def test_bad_refine_points_rejected(tmp_path, value):
    text = QUICK.read_text().replace('spacing = "log"\n', f'spacing = "log"\nrefine_points = {value}\n', 1)
    path = tmp_path / "study.toml"
    path.write_text(text)
    with pytest.raises(StudyError) as info:
        load_study(path)
    assert any(p.startswith("[frequency] refine_points:") or "refine_points" in p for p in info.value.problems)
    with pytest.raises(InputError, match=r"refine_points: -1; expected an integer >= 0"):
        Reduction(refine_points=-1)


def test_refine_points_read_from_the_study_file(tmp_path):
    text = QUICK.read_text().replace('spacing = "log"\n', 'spacing = "log"\nrefine_points = 64\n', 1)
    path = tmp_path / "study.toml"
    path.write_text(text)
    assert load_study(path).frequency.refine_points == 64
    assert load_study(QUICK).frequency.refine_points == 0


def test_refine_points_reach_the_runs_reduction(tmp_path):
    from impmob_uq.study.run import _reduction

    text = QUICK.read_text().replace('spacing = "log"\n', 'spacing = "log"\nrefine_points = 64\n', 1)
    path = tmp_path / "study.toml"
    path.write_text(text)
    assert _reduction(load_study(path), "monte_carlo").refine_points == 64
    assert _reduction(load_study(QUICK), "monte_carlo").refine_points == 0


@pytest.mark.slow  # ~10 s: two runs of the quick study
def test_refined_study_runs_end_to_end_and_says_so_in_its_manifest(tmp_path):
    # [frequency] refine_points = 64 on the quick study (200 log points): the run completes with
    # every design, its manifest records the 64 points per sample (the rms is not the grid's
    # trapezoid any more), and the sampled rms move while the nominal (not refined) does not
    from impmob_uq.io.results import read_results, write_results
    from impmob_uq.study.run import run_study

    text = QUICK.read_text().replace('spacing = "log"\n', 'spacing = "log"\nrefine_points = 64\n', 1)
    path = tmp_path / "study.toml"
    path.write_text(text)
    refined = run_study(load_study(path), quiet=True)
    plain = run_study(load_study(QUICK), quiet=True)
    assert refined.manifest["frequency_grid"]["refine_points"] == 64
    assert "refine_points" not in plain.manifest["frequency_grid"]
    a, b = refined.tables["rms_statistics"], plain.tables["rms_statistics"]
    assert not np.allclose(a["mean"].to_numpy(float), b["mean"].to_numpy(float), rtol=1e-9, atol=0)
    assert np.allclose(a["mean"].to_numpy(float), b["mean"].to_numpy(float), rtol=2e-2)  # a refinement, not another model
    assert refined.tables["nominal_rms"].equals(plain.tables["nominal_rms"])
    folder = write_results(refined, tmp_path / "results", report=False, quiet=True)
    assert read_results(folder).manifest()["frequency_grid"]["refine_points"] == 64
