"""The streamed Sobol' estimator (stats/sobol.py SaltelliAccumulator) and the streamed Saltelli
design (uq/sampling.py saltelli_stream) against the in-memory paths they replace for a
million-row study: the same rows bit for bit, the same indices to 1e-12."""

import numpy as np
import pytest

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.stats.sobol import (
    SaltelliAccumulator,
    sobol_indices,
    sobol_indices_replicated,
    sobol_indices_streamed_replicated,
    sobol_indices_vectorized,
)
from impmob_uq.uq.distributions import LogNormal, LogUniform, Uniform
from impmob_uq.uq.parameters import ParameterSpace, UncertainParameter
from impmob_uq.uq.sampling import make_design, make_replicated_designs, saltelli_stream


def _space(k=7, groups=None):
    dists = [LogNormal.from_cov(1.0, 0.1), Uniform(0.8, 1.2), LogUniform(10.0, 50.0)]
    ps = [UncertainParameter(f"p{i}", dists[i % 3], target="t", mode="value", bounds=(-np.inf, np.inf))
          for i in range(k)]
    return ParameterSpace(ps, groups=groups)


def _model(x):
    """Three outputs with different means, scales and interactions (one of mean 1e3, small spread)."""
    y0 = np.sin(3 * x[:, 0]) + 2 * x[:, 1] ** 2 * x[:, 2] + 0.1 * x[:, 3] * x[:, 0]
    y1 = 1e3 + x[:, 4] * x[:, 5] + np.log(x[:, 2])
    y2 = np.exp(0.2 * x.sum(axis=1))
    return np.stack([y0, y1, y2], axis=1)


def _feed(acc, Y, sizes):
    """Feed ``Y`` in chunks of the given numbers of blocks (cycled)."""
    b, i = 0, 0
    while b < acc.N:
        nb = min(sizes[i % len(sizes)], acc.N - b)
        acc.add(Y[b * acc.step:(b + nb) * acc.step])
        b, i = b + nb, i + 1
    return acc.result()


@pytest.mark.parametrize("second", [False, True])
def test_stream_rows_equal_the_design_bit_for_bit(second):
    # the same rows as make_design (SALib's sampler), any row range, not only whole blocks
    space = _space()
    d = make_design(space, "saltelli", 32, seed=5, calc_second_order=second)
    s = saltelli_stream(space, 32, seed=5, calc_second_order=second)
    assert s.n_samples == d.n_samples == 32 * (2 * 7 + 2 if second else 7 + 2)
    assert np.array_equal(s.values(0, s.n_samples), d.values)
    assert np.array_equal(s.unit_rows(0, s.n_samples), d.unit)
    for a, b in ((3, 100), (17, 18), (s.step, 3 * s.step), (s.n_samples - 5, s.n_samples)):
        assert np.array_equal(s.values(a, b), d.values[a:b])
    assert s.fingerprint() == saltelli_stream(space, 32, seed=5, calc_second_order=second).fingerprint()
    assert s.fingerprint() != saltelli_stream(space, 32, seed=6, calc_second_order=second).fingerprint()


def test_stream_rows_of_a_grouped_space():
    space = _space(6, groups={"g1": ["p0", "p3"], "g2": ["p1"], "g3": ["p2", "p4", "p5"]})
    d = make_design(space, "saltelli", 16, seed=2, calc_second_order=True)
    s = saltelli_stream(space, 16, seed=2, calc_second_order=True)
    assert s.step == 2 * 3 + 2
    assert np.array_equal(s.values(0, s.n_samples), d.values)


def test_stream_refuses_what_make_design_refuses():
    with pytest.raises(InputError, match="power of two"):
        saltelli_stream(_space(), 24, seed=1)
    with pytest.raises(InputError, match="seed"):
        saltelli_stream(_space(), 16, seed=-1)
    with pytest.raises(InputError, match="rows"):
        saltelli_stream(_space(), 16, seed=1).values(0, 10**6)


@pytest.mark.parametrize("second", [False, True])
def test_accumulator_equals_the_in_memory_estimator(second):
    # S1, ST and their bootstrap half-widths as sobol_indices_vectorized (SALib's draw of the
    # resamples), for uneven chunks; the output of mean 1e3 tests the shifted sums of squares
    space = _space()
    d = make_design(space, "saltelli", 64, seed=3, calc_second_order=second)
    Y = _model(d.values)
    problem = space.to_salib_problem()
    ref = sobol_indices_vectorized(Y, problem, calc_second_order=second, seed=9)
    acc = SaltelliAccumulator(problem, 64, 3, calc_second_order=second, seed=9)
    res = _feed(acc, Y, [5, 1, 13])
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_allclose(getattr(res, key), getattr(ref, key), rtol=0, atol=1e-12)
    assert res.n_base == 64 and res.names == ref.names
    assert (res.S2 is None) == (not second)


def test_second_order_equals_salib():
    # S2 and its bootstrap half-width equal SALib's analyze (sobol_indices) to 1e-12, every pair
    space = _space()
    d = make_design(space, "saltelli", 64, seed=3, calc_second_order=True)
    Y = _model(d.values)
    problem = space.to_salib_problem()
    res = _feed(SaltelliAccumulator(problem, 64, 3, calc_second_order=True, seed=9), Y, [4, 9])
    names = list(space.names)
    for c in range(3):
        df = sobol_indices(Y[:, c], problem, calc_second_order=True, seed=9)
        s2 = df[[f"S2_{n}" for n in names]].to_numpy()
        s2c = df[[f"S2_conf_{n}" for n in names]].to_numpy()
        assert np.array_equal(np.isnan(s2), np.isnan(res.S2[:, :, c]))  # upper triangle only
        np.testing.assert_allclose(res.S2[:, :, c], s2, rtol=0, atol=1e-12)
        np.testing.assert_allclose(res.S2_conf[:, :, c], s2c, rtol=0, atol=1e-12)


def test_grouped_accumulator_equals_the_in_memory_estimator():
    space = _space(6, groups={"g1": ["p0", "p3"], "g2": ["p1"], "g3": ["p2", "p4", "p5"]})
    d = make_design(space, "saltelli", 32, seed=4)
    Y = _model(d.values)
    problem = space.to_salib_problem()
    ref = sobol_indices_vectorized(Y, problem, seed=3)
    res = _feed(SaltelliAccumulator(problem, 32, 3, seed=3), Y, [7])
    assert res.names == ("g1", "g2", "g3")
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_allclose(getattr(res, key), getattr(ref, key), rtol=0, atol=1e-12)


def test_ishigami_second_order_from_the_stream():
    # analytic Ishigami indices (a = 7, b = 0.1; Saltelli et al. 2008, 4.5): S1 = 0.3139,
    # 0.4424, 0; S13 = 0.2437, S12 = S23 = 0; from the streamed design and the accumulator
    a, b = 7.0, 0.1
    v1, v2, v13 = 0.5 * (1 + b * np.pi**4 / 5) ** 2, a**2 / 8, b**2 * np.pi**8 * (1 / 18 - 1 / 50)
    var = v1 + v2 + v13
    space = ParameterSpace([UncertainParameter(f"x{i}", Uniform(-np.pi, np.pi), target="t", mode="value",
                                               bounds=(-np.inf, np.inf)) for i in (1, 2, 3)])
    s = saltelli_stream(space, 4096, seed=7, calc_second_order=True)
    acc = SaltelliAccumulator(space.to_salib_problem(), 4096, 1, calc_second_order=True, bootstrap=False)
    for blk in range(0, 4096, 512):
        x = s.values(blk * s.step, (blk + 512) * s.step)
        acc.add((np.sin(x[:, 0]) + a * np.sin(x[:, 1]) ** 2 + b * x[:, 2] ** 4 * np.sin(x[:, 0]))[:, None])
    res = acc.result()
    np.testing.assert_allclose(res.S1[:, 0], [v1 / var, v2 / var, 0.0], atol=0.02)
    np.testing.assert_allclose(res.ST[:, 0], [(v1 + v13) / var, v2 / var, v13 / var], atol=0.02)
    assert abs(res.S2[0, 2, 0] - v13 / var) < 0.03 and abs(res.S2[0, 1, 0]) < 0.03 and abs(res.S2[1, 2, 0]) < 0.03
    assert np.isnan(res.S1_conf).all()


def test_streamed_replicates_equal_the_in_memory_replicates():
    space = _space()
    designs = make_replicated_designs(space, "saltelli", 32, 11, 4, calc_second_order=True)
    Ys = [_model(d.values) for d in designs]
    problem = space.to_salib_problem()
    ref = sobol_indices_replicated(Ys, problem, calc_second_order=True)
    accs = [SaltelliAccumulator(problem, 32, 3, calc_second_order=True, bootstrap=False) for _ in Ys]
    for acc, Y in zip(accs, Ys):
        _feed(acc, Y, [6])
    res = sobol_indices_streamed_replicated(accs)
    assert res.interval == "replicates" and res.replicates == 4
    for key in ("S1", "S1_conf", "ST", "ST_conf"):
        np.testing.assert_allclose(getattr(res, key), getattr(ref, key), rtol=0, atol=1e-12)
    assert np.isfinite(res.S2_conf[0, 1]).all() and np.isnan(res.S2_conf[1, 0]).all()


def test_accumulator_refuses_bad_chunks():
    problem = _space(3).to_salib_problem()
    acc = SaltelliAccumulator(problem, 4, 2)
    with pytest.raises(ShapeError, match="whole Saltelli"):
        acc.add(np.ones((7, 2)))  # 5 rows per block
    with pytest.raises(InputError, match="rows \\[1\\]"):
        acc.add(np.array([[1.0, 2.0], [np.nan, 1.0], [1.0, 1.0], [1.0, 1.0], [1.0, 1.0]]))
    with pytest.raises(InputError, match="0 of 4 base blocks"):
        acc.result()
    acc.add(np.random.default_rng(0).random((20, 2)))
    with pytest.raises(ShapeError, match="past"):
        acc.add(np.ones((5, 2)))
    with pytest.raises(InputError, match="seed"):
        SaltelliAccumulator(problem, 4, 2, seed=0)
