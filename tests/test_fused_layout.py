"""The per-sample cost work of issue 15 item 1: the symmetric kernel's frequency-block layout
(the residual G_res folded into the BLAS product, the elimination in place on its rows, the
last block padded to FREQ_BLOCK frequencies) and the solver's cache of structure-only data.

Oracle: the pure-numpy path (physics.coupling / physics.response: dense complex solves per
frequency, checked against assembled direct solves in test_solver.py). Every comparison
expects 1e-12 relative to each channel's largest value over frequency: the two paths differ
only in the order of floating-point operations (measured: ~1e-13).
"""

from dataclasses import replace

import numpy as np
import pandas as pd
import pytest

import impmob_uq.solver as sv
from impmob_uq.solver import solve
from models import scattered_metop

fused = pytest.importorskip("impmob_uq.physics.fused")


def _rel(a, b, axis=1):
    return float(np.max(np.abs(a - b) / np.max(np.abs(b), axis=axis, keepdims=True)))


def _batched(n=2, seed=3):
    return scattered_metop(n, seed)


NB = fused.FREQ_BLOCK


@pytest.mark.parametrize("n_f", [7, NB, 2 * NB, 2 * NB + 1])
@pytest.mark.parametrize("use_residual", [True, False])
def test_block_counts_and_residual_column_match_numpy(n_f, use_residual):
    # one short block, exactly one and two full blocks, a last block of one frequency; with the
    # residual G_res (its column in the BLAS product) and without (no extra column)
    s = replace(_batched(), use_residual=use_residual)
    f = np.geomspace(20.0, 2000.0, n_f)
    for kw in ({}, {"include_free": False, "include_modal": False}):
        kw["check_truncation"] = False  # without the residual the modes stop below 1.5 x 2 kHz
        a = solve(s, f, use_compiled=True, **kw)
        b = solve(s, f, use_compiled=False, **kw)
        assert _rel(a.psd, b.psd) < 1e-12


def test_residual_column_only_when_the_residual_is_nonzero():
    # the symmetric kernel's modal matrix: K = 36 + 8 rows for 8 DOFs and one source; n modes,
    # plus one column holding G_res's upper triangle (0 on the Q rows) when G_res != 0
    n, p = 21, 8
    rng = np.random.default_rng(0)
    pp_tri = rng.standard_normal((1, n, 36))
    qq = rng.standard_normal((1, n, 8))
    g = rng.standard_normal((3, p, p))
    g = (g + np.swapaxes(g, 1, 2)).reshape(3, p * p)
    with_g = fused._modal_sym(pp_tri, qq, g, p)
    assert with_g.shape == (3, 44, n + 1)
    iu, ju = np.triu_indices(p)
    assert np.array_equal(with_g[:, :36, n], g.reshape(3, p, p)[:, iu, ju])
    assert np.array_equal(with_g[:, 36:, n], np.zeros((3, 8)))
    assert np.array_equal(with_g[1, :36, :n], pp_tri[0].T)
    assert np.array_equal(with_g[2, 36:, :n], qq[0].T)
    assert fused._modal_sym(pp_tri, qq, np.zeros((1, p * p)), p).shape == (1, 44, n)
    # the pivoted kernel's layout: (S|1, n, K)
    assert np.array_equal(fused._modal_kernel(pp_tri, qq)[0], np.concatenate([pp_tri[0], qq[0]], axis=1))


def test_transfer_functions_keep_their_sign():
    # the kernel solves (B - M~^-1) y = A0 with B = -A_c, so y = -H_F: the complex outputs must
    # carry the sign back (the PSDs cannot show it); h_free is A0 before the elimination
    s = _batched()
    f = np.geomspace(20.0, 2000.0, NB + 5)
    a = solve(s, f, use_compiled=True, keep_transfer=True)
    b = solve(s, f, use_compiled=False, keep_transfer=True)
    for name in ("h_force", "h_accel", "h_free"):
        assert _rel(getattr(a, name), getattr(b, name)) < 1e-12, name


def test_channels_cache_follows_the_structure():
    # the channels are cached per structure: a renamed unit or another set of outputs is a new
    # entry, each equal to the uncached builder's table
    s = _batched()
    f = np.geomspace(20.0, 2000.0, 16)
    renamed = replace(s, units=(replace(s.units[0], name="RENAMED"),) + tuple(s.units[1:]))
    for system in (s, renamed, s):
        for free, modal in ((True, True), (False, False), (True, False)):
            got = solve(system, f, include_free=free, include_modal=modal).channels.table
            pd.testing.assert_frame_equal(got, sv._build_channels(system, free, modal).table)
    names = solve(renamed, f).channels.names
    assert "RENAMED/accel/" + s.units[0].interface_dofs[0] in names
    assert not any(n.startswith(s.units[0].name + "/") for n in names)


def test_each_result_has_its_own_channel_table():
    # a caller editing one result's table must not change the next result's (the cache keeps
    # its own copy)
    s = _batched()
    f = np.geomspace(20.0, 2000.0, 16)
    first = solve(s, f)
    first.channels.table["channel"] = "edited"
    first.channels.table.loc[0, "unit"] = "edited"
    again = solve(s, f).channels
    assert again.names == sv._build_channels(s, True, True).names
    assert sv.build_channels(s).names == again.names
    assert again.index(s.units[0].name, "accel", s.units[0].interface_dofs[0]) == 0


@pytest.mark.parametrize("grid", [[10.0, np.nan, 30.0], [10.0, 20.0, np.inf], [10.0, np.inf, np.inf],
                                  [0.0, 10.0], [-np.inf, 10.0], [10.0, 10.0, 20.0], [30.0, 20.0], [10.0],
                                  [[10.0, 20.0]]])
def test_the_grid_fast_path_lets_no_bad_grid_through(grid):
    # check_frequency_grid accepts a grid at once when it increases from a positive first to a
    # finite last value; every other grid takes the detailed checks and raises an InputError
    from impmob_uq.errors import InputError

    with pytest.raises(InputError, match="frequency grid"):
        sv.check_frequency_grid(grid)
    assert np.array_equal(sv.check_frequency_grid([1e-3, 2.0, 1e6]), [1e-3, 2.0, 1e6])


def test_a_results_channels_pickle_and_read_like_the_table():
    # a result's channels (copied from the cache on first read of the table) go through pickle,
    # as to and from a worker process, before and after the table was read
    import pickle

    s = _batched()
    f = np.geomspace(20.0, 2000.0, 16)
    ref = sv._build_channels(s, True, True)
    for touch in (False, True):
        ch = solve(s, f).channels
        if touch:
            assert ch.names == ref.names
        back = pickle.loads(pickle.dumps(ch))
        pd.testing.assert_frame_equal(back.table, ref.table)
        assert back.index(s.units[1].name, "force", s.units[1].interface_dofs[0]) == \
            ref.index(s.units[1].name, "force", s.units[1].interface_dofs[0])
