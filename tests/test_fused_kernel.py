"""The frequency-blocked symmetric kernel of impmob_uq.physics.fused (issue 15 item 1) against the
pure-numpy path (physics.coupling / physics.response, the oracle here: a different formulation,
dense complex solves per frequency, which other tests check against assembled direct solves).

Every test expects agreement to 1e-12 relative to each channel's largest value over frequency:
the two paths differ only in the order of floating-point operations (measured: ~5e-14).
"""

from dataclasses import replace

import numpy as np
import pytest

from impmob_uq.model import Excitation, Source
from impmob_uq.solver import solve
from models import scattered_metop

fused = pytest.importorskip("impmob_uq.physics.fused")


class Flat:
    def __init__(self, level=1.0):
        self.level = level

    def asd_at(self, f):
        return np.full(np.shape(f), self.level)


def _rel(a, b, axis):
    return float(np.max(np.abs(a - b) / np.max(np.abs(b), axis=axis, keepdims=True)))


def _metop(n_samples=3, two_sources=True, hysteretic=False, seed=7):
    """MetOp-size model, batched (carrier and unit frequencies scattered), with a base source and,
    optionally, an uncorrelated force at the first unit's DOF (two sources: n_src = 2)."""
    s = scattered_metop(n_samples, seed)
    car, units, exc = s.carrier, s.units, s.excitation
    if hysteretic:
        car = replace(car, damping_model="hysteretic", damping=2 * car.damping)
    if two_sources:
        car = replace(car, force_shapes=np.asarray(car.mode_shapes)[:, :1], force_labels=["F"])
        exc = Excitation(tuple(exc.sources) + (Source("force", "F", Flat(3.0)),))
    return replace(s, carrier=car, units=units, excitation=exc)


# 300 frequencies: two full blocks of FREQ_BLOCK = 128 and a partial one of 44
F_HZ = np.geomspace(20.0, 2000.0, 300)


def test_blocks_cover_a_partial_last_block():
    assert F_HZ.size % fused.FREQ_BLOCK != 0 and F_HZ.size > 2 * fused.FREQ_BLOCK


@pytest.mark.parametrize("hysteretic", [False, True])
def test_psd_mode_with_free_and_modal_channels_and_two_sources(hysteretic):
    # PSD mode of the symmetric kernel: interface accelerations, forces, free accelerations and
    # the unit modes' accelerations, two uncorrelated sources (Eqs. 29-30 summed over sources)
    s = _metop(hysteretic=hysteretic)
    a = solve(s, F_HZ, use_compiled=True)
    b = solve(s, F_HZ, use_compiled=False)
    assert a.psd.shape == b.psd.shape and a.psd.shape[-1] == 8 * 3 + sum(u.n_modes for u in s.units)
    assert _rel(a.psd, b.psd, axis=1) < 1e-12


def test_transfer_functions_of_the_symmetric_kernel():
    # keep_transfer: the complex H_F, H_U, A0 and modal transfer functions, not only the PSDs
    s = _metop()
    a = solve(s, F_HZ, use_compiled=True, keep_transfer=True)
    b = solve(s, F_HZ, use_compiled=False, keep_transfer=True)
    for name in ("h_force", "h_accel"):
        x, y = getattr(a, name), getattr(b, name)
        assert x is not None and x.shape == y.shape
        assert _rel(x, y, axis=1) < 1e-12, name
    assert _rel(a.psd, b.psd, axis=1) < 1e-12


def test_damped_residual_factor_in_the_symmetric_kernel():
    # hysteretic carrier with the damped static residual: the factor r(omega) of each frequency
    s = replace(_metop(two_sources=False, hysteretic=True), damped_residual=True)
    a = solve(s, F_HZ, use_compiled=True)
    b = solve(s, F_HZ, use_compiled=False)
    assert _rel(a.psd, b.psd, axis=1) < 1e-12


def test_some_weak_pivots_are_redone_by_the_pivoted_kernel(monkeypatch):
    # a ratio of 0.5 flags the frequencies whose pivot is below half its row's largest entry:
    # some but not all of them (counted by wrapping the pivoted kernel); those are redone by the
    # LU with partial pivoting and the result still equals the numpy path
    s = _metop(two_sources=False)
    ref = solve(s, F_HZ, use_compiled=False)
    redone = []
    orig = fused._kernel

    def counting(car, units, out, status):
        redone.append(car.omega.size)
        return orig(car, units, out, status)

    monkeypatch.setattr(fused, "_kernel", counting)
    monkeypatch.setattr(fused, "WEAK_PIVOT_RATIO", 0.5)
    for keep in (False, True):
        redone.clear()
        r = solve(s, F_HZ, use_compiled=True, keep_transfer=keep)
        assert 0 < sum(redone) < 3 * F_HZ.size
        assert _rel(r.psd, ref.psd, axis=1) < 1e-12


def test_stage_stops_leave_the_full_run_unchanged():
    # the benchmark's stop_after switch: a stopped run returns (incomplete numbers, no error), and
    # the full run afterwards is the same as before it (no state kept between calls)
    import impmob_uq.solver as sv
    from impmob_uq.physics.fused import PsdRequest

    s = _metop(two_sources=False)
    f = F_HZ
    omega = 2 * np.pi * f
    idx = [s.unit_dof_indices(u.name) for u in s.units]
    channels = sv.build_channels(s, False, False)
    req = PsdRequest(s.excitation.input_psd(f), *sv._psd_columns(s, idx, channels, False, False))
    g = s.carrier.residual_compliance()
    full = sv._compiled_transfer(omega, s.carrier, s.excitation, g, None, s.units, idx, req)[4]
    for k in range(7):
        sv._compiled_transfer(omega, s.carrier, s.excitation, g, None, s.units, idx, req, stop_after=k)
    again = sv._compiled_transfer(omega, s.carrier, s.excitation, g, None, s.units, idx, req)[4]
    assert np.array_equal(full, again)
    ref = solve(s, f, use_compiled=False, include_free=False, include_modal=False).psd
    assert _rel(full, ref, axis=1) < 1e-12
