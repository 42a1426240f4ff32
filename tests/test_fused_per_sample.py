"""Per-sample frequencies in the compiled kernels of impmob_uq.physics.fused (issue 15 item 3: the
refinement's own points, ``solve(batch, f)`` with f (S, E), on the fused kernel, not only numpy).

The oracle is the pure-numpy path (physics.coupling / physics.response: dense complex solves per
frequency, which other tests check against assembled direct solves), on the same per-sample grids.
Every comparison expects agreement to 1e-12 relative (to each channel's largest value over a
sample's frequencies for PSDs and transfer functions, to each value for mean squares): the two
paths differ only in the order of floating-point operations (measured: ~1e-13). The common grid
given as (1, F) must give the numbers of the 1-D call bit for bit (``np.array_equal``): the kernel
reads the same values and does the same operations; the shipped studies' results depend on it.

The rows are shuffled (not sorted): the solve is pointwise in frequency.
"""

from dataclasses import replace
from functools import partial
from pathlib import Path

import numpy as np
import pytest
from models import scattered_metop

import impmob_uq.solver as sv
from impmob_uq.model import Excitation, Source
from impmob_uq.physics.spectral import trapezoid_weights
from impmob_uq.solver import solve

fused = pytest.importorskip("impmob_uq.physics.fused")
pytestmark = pytest.mark.skipif(not sv.HAVE_FUSED, reason="compiled kernel switched off (IMPMOB_UQ_NUMBA=0)")

STUDIES = Path(__file__).resolve().parents[1] / "studies"
# E = 300 points per sample: two full blocks of FREQ_BLOCK = 128 and a partial one of 44
E = 300


class Flat:
    def asd_at(self, f):
        return np.full(np.shape(f), 3.0)


def _rows(n_samples, n_points=E, seed=1, lo=20.0, hi=2000.0):
    """Each sample's own frequencies, log-uniform over [lo, hi], in random order."""
    return np.exp(np.random.default_rng(seed).uniform(np.log(lo), np.log(hi), (n_samples, n_points)))


def _rel(a, b):
    """Largest |a - b| relative to each sample's and channel's largest |b| over frequency (axis 1)."""
    return float(np.max(np.abs(a - b) / np.max(np.abs(b), axis=1, keepdims=True)))


def _batch(n=4, seed=3, two_sources=False, hysteretic=False, damped_residual=False):
    s = scattered_metop(n, seed)
    car, exc = s.carrier, s.excitation
    if hysteretic:
        car = replace(car, damping_model="hysteretic", damping=2 * car.damping)
    if two_sources:
        car = replace(car, force_shapes=np.asarray(car.mode_shapes)[:, :1], force_labels=["F"])
        exc = Excitation(tuple(exc.sources) + (Source("force", "F", Flat()),))
    return replace(s, carrier=car, excitation=exc, damped_residual=damped_residual)


def _both(system, f, **kw):
    return solve(system, f, use_compiled=True, **kw), solve(system, f, use_compiled=False, **kw)


def _assert_twins(system, f, **kw):
    a, b = _both(system, f, check_truncation=False, **kw)
    assert a.psd.shape == b.psd.shape == f.shape + (a.psd.shape[-1],)
    assert _rel(a.psd, b.psd) < 1e-12
    if b.mean_square is not None:
        assert a.mean_square.shape == b.mean_square.shape
        np.testing.assert_allclose(a.mean_square, b.mean_square, rtol=1e-12, atol=0)
    return a, b


def test_rows_are_shuffled_and_span_a_partial_block():
    f = _rows(4)
    assert not np.all(np.diff(f, axis=-1) > 0, axis=-1).any()
    assert E % fused.FREQ_BLOCK != 0 and E > 2 * fused.FREQ_BLOCK


def test_per_sample_grids_take_the_compiled_kernel(monkeypatch):
    # the (S, E) solve calls the symmetric kernel once with omega (S, E), not the numpy path
    seen = []
    orig = fused.fused_transfer_functions

    def spy(omega, *a, **k):
        seen.append(np.shape(omega))
        return orig(omega, *a, **k)

    monkeypatch.setattr(sv, "fused_transfer_functions", spy)
    s = _batch()
    solve(s, _rows(4), check_truncation=False)
    assert seen == [(4, E)]
    seen.clear()
    solve(s, _rows(4), check_truncation=False, use_compiled=False)
    assert seen == []


@pytest.mark.parametrize("hysteretic", [False, True])
@pytest.mark.parametrize("two_sources", [False, True])
def test_per_sample_psd_mode_equals_numpy(hysteretic, two_sources):
    # PSD mode: interface accelerations, forces, unit modes and free accelerations; viscous and
    # hysteretic carrier damping; one base source, or a base and an uncorrelated force
    _assert_twins(_batch(hysteretic=hysteretic, two_sources=two_sources), _rows(4))


@pytest.mark.parametrize("hysteretic", [False, True])
def test_per_sample_damped_residual(hysteretic):
    # the damped residual's factor r(omega) at each sample's own points: (S, E) per sample for a
    # hysteretic carrier (eta of each sample) and for viscous damping with Rayleigh beta (r of omega)
    s = _batch(hysteretic=hysteretic, damped_residual=True)
    if not hysteretic:
        s = replace(s, carrier=replace(s.carrier, stiffness_damping_beta_s=2e-5))
    assert sv.residual_damping_factor(2 * np.pi * _rows(4), s.carrier.damping_model, s.carrier.damping,
                                      s.carrier.stiffness_damping_beta_s).shape == (4, E)
    _assert_twins(s, _rows(4, seed=2))


def test_per_sample_psd_scale_and_mean_square_weights():
    # the runner's excitation-level factor and per-sample weights (S, E): both added in the kernel
    s = _batch(two_sources=True)
    f = _rows(4, seed=3)
    w = np.random.default_rng(4).uniform(0.0, 2.0, f.shape)
    scale = np.array([1.0, 0.37, 2.5, 1e-3])
    a, _ = _assert_twins(s, f, psd_scale=scale, mean_square_weights=w)
    # the kernel's sums are numpy's expression on its own PSDs, bit for bit
    assert np.array_equal(a.mean_square, np.sum(a.psd * w[..., :, None], axis=-2))


def test_per_sample_transfer_functions():
    # keep_transfer: the kernel's complex H_F, H_U, A0 at each sample's points, then Eqs. (29)-(30)
    a, b = _both(_batch(two_sources=True), _rows(4, seed=5), check_truncation=False, keep_transfer=True)
    for name in ("h_force", "h_accel", "h_free"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.shape == y.shape == (4, E, 8, 2)
        assert _rel(x, y) < 1e-12, name
    assert _rel(a.psd, b.psd) < 1e-12


@pytest.mark.parametrize("keep", [False, True])
def test_per_sample_weak_pivots_are_redone_by_the_pivoted_kernel(monkeypatch, keep):
    # a ratio of 0.5 flags the frequencies whose pivot is below half its row's largest entry: some
    # but not all of each sample's points (counted by wrapping the pivoted kernel, which gets that
    # sample's own frequencies as omega (1, k)); redone by the LU with partial pivoting, with the
    # sample's input PSDs, damped-residual factor and weights at those points
    s = _batch(hysteretic=True, damped_residual=True)
    f = _rows(4, seed=6)
    w = np.random.default_rng(7).uniform(0.0, 2.0, f.shape)
    scale = np.array([2.0, 0.5, 1.0, 3.0])
    ref = solve(s, f, use_compiled=False, check_truncation=False, psd_scale=scale, mean_square_weights=w)
    redone = []
    orig = fused._kernel

    def counting(car, units, out, status):
        assert car.omega.shape[0] == 1
        redone.append(car.omega.shape[1])
        return orig(car, units, out, status)

    monkeypatch.setattr(fused, "_kernel", counting)
    monkeypatch.setattr(fused, "WEAK_PIVOT_RATIO", 0.5)
    r = solve(s, f, use_compiled=True, check_truncation=False, keep_transfer=keep, psd_scale=scale,
              mean_square_weights=w)
    assert len(redone) > 1 and 0 < sum(redone) < 4 * E
    assert _rel(r.psd, ref.psd) < 1e-12
    np.testing.assert_allclose(r.mean_square, ref.mean_square, rtol=1e-12, atol=0)


def test_per_sample_general_lu_kernel(monkeypatch):
    # the general kernel (block-diagonal M~, LU with partial pivoting) on every sample's points
    monkeypatch.setattr(sv, "fused_transfer_functions", partial(fused.fused_transfer_functions, use_symmetric=False))
    _assert_twins(_batch(two_sources=True, hysteretic=True, damped_residual=True), _rows(4, seed=8))
    a, b = _both(_batch(), _rows(4, seed=9), check_truncation=False, keep_transfer=True)
    assert _rel(a.h_accel, b.h_accel) < 1e-12


@pytest.mark.parametrize("symmetric", [True, False])
def test_per_sample_rows_equal_common_grid_solves_of_each_row(monkeypatch, symmetric):
    # both kernels on omega (S, F) against each sample solved alone with its row as the common grid
    # (F,): the same arithmetic per frequency (1e-12; the BLAS products' blocking may differ)
    monkeypatch.setattr(sv, "fused_transfer_functions",
                        partial(fused.fused_transfer_functions, use_symmetric=symmetric))
    s = _batch(n=3, hysteretic=True, damped_residual=True, two_sources=True)
    f = _rows(3, 40, seed=10)
    w = np.random.default_rng(12).uniform(0.0, 2.0, f.shape)
    for kw in ({"mean_square_weights": w}, {"keep_transfer": True}):
        per = solve(s, f, check_truncation=False, **kw)
        for i in range(3):
            o = np.argsort(f[i])  # a common grid is increasing: row i sorted, the results permuted
            one = solve(s, f[i, o], check_truncation=False, **{k: v[i, o] if k == "mean_square_weights" else v
                                                               for k, v in kw.items()})
            assert _rel(per.psd[i:i + 1, o], one.psd[i:i + 1]) < 1e-12
            if "keep_transfer" in kw:
                assert _rel(per.h_accel[i:i + 1, o], one.h_accel[i:i + 1]) < 1e-12
            else:
                np.testing.assert_allclose(per.mean_square[i], one.mean_square[i], rtol=1e-12, atol=0)


def test_an_unbatched_system_takes_the_grids_batch():
    # the leading axes of f broadcast with the system's: the unbatched MetOp-like system on (3, E)
    # grids gives (3, E, channels)
    from impmob_uq.paper_data import metop_like_system

    s = metop_like_system()
    assert s.carrier.batch_shape == () and all(u.batch_shape == () for u in s.units)
    a, _ = _assert_twins(s, _rows(3, seed=11), psd_scale=np.array([1.0, 2.0, 0.5]))
    assert a.psd.shape[:2] == (3, E)


@pytest.mark.parametrize("case", ["viscous", "hysteretic_damped", "two_sources_scaled"])
def test_common_grid_as_one_row_is_the_1d_call_bit_for_bit(case):
    # f (1, F) and (S, F) with every row the common grid give the 1-D call's numbers exactly
    s = {"viscous": _batch(), "hysteretic_damped": _batch(hysteretic=True, damped_residual=True),
         "two_sources_scaled": _batch(two_sources=True)}[case]
    f = np.geomspace(20.0, 2000.0, E)
    kw = {"check_truncation": False}
    if case == "two_sources_scaled":
        kw.update(psd_scale=np.array([1.0, 0.37, 2.5, 1e-3]))
    w = trapezoid_weights(f)
    one_d = solve(s, f, mean_square_weights=w, **kw)
    row = solve(s, f[None], mean_square_weights=w[None], **kw)
    every = solve(s, np.tile(f, (4, 1)), mean_square_weights=np.tile(w, (4, 1)), **kw)
    assert one_d.mean_square is not None
    for r in (row, every):
        assert np.array_equal(r.psd, one_d.psd)
        assert np.array_equal(r.mean_square, one_d.mean_square)
    kt = solve(s, f, keep_transfer=True, **kw)
    kt_row = solve(s, f[None], keep_transfer=True, **kw)
    for name in ("h_force", "h_accel", "h_free", "psd"):
        assert np.array_equal(getattr(kt_row, name), getattr(kt, name)), name


def test_main_study_held_out_samples_per_sample_grids():
    # studies/metop_panel_uq.toml: five held-out samples of its space (uniform draws, seed 7, as
    # benchmarks/bench_refine.py), each on its own refinement points (bisection_points of its
    # 250-point common-grid PSDs, shuffled) with the runner's psd_scale; PSDs and weighted sums
    from impmob_uq.physics.refine import bisection_points
    from impmob_uq.study.config import load_study
    from impmob_uq.uq.apply import apply_samples

    st = load_study(STUDIES / "metop_panel_uq.toml")
    unit = np.random.default_rng(7).random((5, st.space.dimension))
    held, scale = apply_samples(st.system, st.bindings(), st.space.transform(unit))
    f = np.geomspace(st.frequency.min_hz, st.frequency.max_hz, 250)
    fe = bisection_points(f, solve(held, f, check_truncation=False, psd_scale=scale).psd, 150)
    fe = np.random.default_rng(8).permuted(fe, axis=-1)
    w = np.random.default_rng(9).uniform(0.5, 1.5, fe.shape)
    _assert_twins(held, fe, psd_scale=scale, mean_square_weights=w)


def test_one_point_per_sample():
    # E = 1: a block of one frequency per sample (the kernel's smallest partial block)
    a, _ = _assert_twins(_batch(), _rows(4, 1, seed=13), mean_square_weights=np.full((4, 1), 0.5))
    assert a.psd.shape[:2] == (4, 1)


def test_kernel_shapes_are_checked(monkeypatch):
    # fused_transfer_functions (the arguments of a valid common-grid solve, caught) with a grid of
    # neither one row nor one per sample, and with request arrays at other frequencies
    from impmob_uq.errors import ShapeError

    got = []
    orig = fused.fused_transfer_functions
    monkeypatch.setattr(sv, "fused_transfer_functions", lambda *a, **k: got.append((a, k)) or orig(*a, **k))
    s = _batch(n=3)
    solve(s, np.geomspace(20.0, 2000.0, 10), check_truncation=False, mean_square_weights=np.ones(10))
    (args, kw), = got
    om = 2 * np.pi * _rows(2, 10)
    with pytest.raises(ShapeError, match=r"omega has shape \(2, 10\); expected \(10,\), \(1, 10\) or \(3, 10\)"):
        orig(om, *args[1:], **kw)
    req = kw["psd_request"]
    with pytest.raises(ShapeError, match=r"PsdRequest.input_psd: shape \(1, 11, 1\); expected \(10, 1\)"):
        orig(*args, **{**kw, "psd_request": req._replace(input_psd=np.ones((11, 1)))})
    with pytest.raises(ShapeError, match=r"PsdRequest.weights: shape \(2, 10\); expected \(10,\) or \(1 or 3, 10\)"):
        orig(*args, **{**kw, "psd_request": req._replace(weights=np.ones((2, 10)))})
