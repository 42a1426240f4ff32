"""solve(..., psd_scale=, mean_square_weights=): the compiled kernel scales each sample's PSDs and
adds the runner's trapezoid sums while it stores them (issue 15 item 1, the rms without a pass
over the PSDs afterwards).

The oracle is the pair of numpy expressions the runner evaluated before (and every other path
still evaluates): ``psd * scale[:, None, None]`` and ``np.sum(psd * w[:, None], axis=-2)``. The
kernel performs the same IEEE operations in the same order (one product, then one sum per
frequency, in frequency order; no FMA as fastmath is off), so every test expects the numbers
bit for bit (``np.array_equal``), not to a tolerance.
"""

from dataclasses import replace

import numpy as np
import pytest

from impmob_uq.errors import InputError
from impmob_uq.model import Excitation, Source
from impmob_uq.paper_data import metop_like_system
from impmob_uq.physics.spectral import trapezoid_weights
from impmob_uq.solver import solve
from models import scattered_metop

fused = pytest.importorskip("impmob_uq.physics.fused")

# two full blocks of FREQ_BLOCK = 128 frequencies and a partial one of 44
F_HZ = np.geomspace(20.0, 2000.0, 300)
W = trapezoid_weights(F_HZ)


class Flat:
    def asd_at(self, f):
        return np.full(np.shape(f), 3.0)


def _batch(n=4, seed=3, two_sources=False):
    s = scattered_metop(n, seed)
    car, units, exc = s.carrier, s.units, s.excitation
    if two_sources:
        car = replace(car, force_shapes=np.asarray(car.mode_shapes)[:, :1], force_labels=["F"])
        exc = Excitation(tuple(exc.sources) + (Source("force", "F", Flat()),))
    return replace(s, carrier=car, units=units, excitation=exc)


def _expected(psd, scale):
    p = psd * scale[:, None, None]
    return p, np.sum(p * W[:, None], axis=-2)


@pytest.mark.parametrize("channels", [{"include_free": False, "include_modal": False}, {}])
@pytest.mark.parametrize("two_sources", [False, True])
def test_kernel_scale_and_mean_squares_are_the_numpy_expressions_bit_for_bit(channels, two_sources):
    # 16 channels (accel, force) or 37 (+ modal, free), one or two sources, 4 samples
    s = _batch(two_sources=two_sources)
    scale = np.array([1.0, 0.37, 2.5, 1e-3])
    ref = solve(s, F_HZ, check_truncation=False, use_compiled=True, **channels)
    got = solve(s, F_HZ, check_truncation=False, use_compiled=True, psd_scale=scale, mean_square_weights=W,
                **channels)
    p, ms = _expected(ref.psd, scale)
    assert got.mean_square.shape == (4, p.shape[-1])
    assert np.array_equal(got.psd, p)
    assert np.array_equal(got.mean_square, ms)
    # the numpy path: the same definition, equal to the kernel's numbers to 1e-12 (rounding order)
    twin = solve(s, F_HZ, check_truncation=False, use_compiled=False, psd_scale=scale, mean_square_weights=W,
                 **channels)
    np.testing.assert_allclose(twin.mean_square, got.mean_square, rtol=1e-12, atol=0)


def test_weights_alone_and_scale_alone():
    s = _batch(n=2)
    ref = solve(s, F_HZ, check_truncation=False).psd
    only_w = solve(s, F_HZ, check_truncation=False, mean_square_weights=W)
    assert np.array_equal(only_w.psd, ref)
    assert np.array_equal(only_w.mean_square, np.sum(ref * W[:, None], axis=-2))
    only_s = solve(s, F_HZ, check_truncation=False, psd_scale=np.array([2.0, 0.5]))
    assert only_s.mean_square is None
    assert np.array_equal(only_s.psd, ref * np.array([2.0, 0.5])[:, None, None])
    assert solve(s, F_HZ, check_truncation=False).mean_square is None


def test_weak_pivots_redone_keep_the_bits(monkeypatch):
    # a weak-pivot ratio of 0.5 sends some frequencies to the pivoted kernel: their PSDs are
    # written afterwards, then scaled and the sample's mean squares added again, in the same order
    s = _batch()
    scale = np.array([1.0, 0.37, 2.5, 1e-3])
    monkeypatch.setattr(fused, "WEAK_PIVOT_RATIO", 0.5)
    ref = solve(s, F_HZ, check_truncation=False)
    got = solve(s, F_HZ, check_truncation=False, psd_scale=scale, mean_square_weights=W)
    p, ms = _expected(ref.psd, scale)
    assert np.array_equal(got.psd, p) and np.array_equal(got.mean_square, ms)


def test_an_unbatched_system_takes_the_batch_of_the_scale():
    # the runner's case of parameters that act on the excitation level only: the PSD of one solve,
    # times each sample's factor (numpy broadcasting, outside the kernel)
    s = metop_like_system()
    scale = np.array([1.0, 4.0, 0.25])
    ref = solve(s, F_HZ, check_truncation=False).psd
    got = solve(s, F_HZ, check_truncation=False, psd_scale=scale, mean_square_weights=W)
    assert got.psd.shape == (3,) + ref.shape
    assert np.array_equal(got.psd, ref * scale[:, None, None])
    assert np.array_equal(got.mean_square, np.sum(got.psd * W[:, None], axis=-2))


def test_bad_weights_and_scale_are_input_errors():
    s = _batch(n=2)
    with pytest.raises(InputError, match=r"mean_square_weights has shape \(299,\); expected \(300,\)"):
        solve(s, F_HZ, mean_square_weights=W[:-1])
    with pytest.raises(InputError, match=r"psd_scale has shape \(3,\); expected the batch shape \(2,\)"):
        solve(s, F_HZ, check_truncation=False, psd_scale=np.ones(3))


def test_the_runners_chunk_equals_its_reduction_of_the_scaled_psd():
    # evaluate_chunk (solve with the scale and weights, reduce_psd given the mean squares) against
    # the runner's former arithmetic: solve, psd * scale, reduce_psd's own trapezoid sums
    from impmob_uq.runner import Reduction, RunContext, reduce_psd
    from impmob_uq.runner.executor import evaluate_chunk
    from impmob_uq.uq.apply import apply_samples, bind

    system = metop_like_system()
    u = system.units[0]
    bindings = bind(system, ["f1", "level", "c2"], [f"unit:{u.name}.frequency[1]", "excitation.level",
                                                    "carrier.frequency[2]"], ["factor", "factor", "factor"])
    ctx = RunContext(system, bindings, F_HZ, Reduction(band_edges_hz=((20.0, 100.0), (100.0, 2000.0))))
    values = np.array([[1.0, 1.0, 1.0], [1.1, 0.3, 0.95], [0.9, 2.0, 1.05]])
    got = evaluate_chunk(ctx, 0, 0, values, fail_fast=True)
    batch, scale = apply_samples(system, bindings, values)
    psd = solve(batch, F_HZ, check_truncation=False).psd * scale[:, None, None]
    rms, band, _ = reduce_psd(ctx, psd)
    assert np.array_equal(got.rms, rms)
    assert np.array_equal(got.band_ms, band)
