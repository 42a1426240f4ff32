"""Parameters, parameter spaces and sample designs."""

import math
import re

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.uq.distributions import LogNormal, TruncatedNormal
from impmob_uq.uq.parameters import ParameterSpace, UncertainParameter
from impmob_uq.uq.sampling import METHODS, SampleDesign, expected_rows, make_design


def _params():
    return [
        UncertainParameter("carrier.stiffness_factor", {"dist": "lognormal", "median": 1.0, "cov": 0.1},
                           target="carrier.frequency[*]", mode="factor"),
        UncertainParameter("MEPED.q", {"dist": "loguniform", "low": 10, "high": 50},
                           target="unit:MEPED.damping[*]", mode="value"),
        UncertainParameter("MEPED.mass_factor", {"dist": "normal", "mean": 1.0, "cov": 0.2},
                           target="unit:MEPED.mass", mode="factor", truncate=True),
        UncertainParameter("excitation.level_db", {"dist": "uniform", "low": -1.0, "high": 1.0},
                           target="excitation.level_db", mode="offset_db"),
    ]


@pytest.fixture
def space():
    return ParameterSpace(_params())


# ---------------------------------------------------------------------------
# parameters
# ---------------------------------------------------------------------------
def test_normal_on_mass_refused_without_truncate():
    with pytest.raises(InputError) as err:
        UncertainParameter("MEPED.mass", {"dist": "normal", "mean": 2.0, "std": 0.3},
                           target="unit:MEPED.mass", mode="value")
    msg = str(err.value)
    assert "MEPED.mass" in msg and "truncate=True" in msg and "[0.0, inf]" in msg


def test_truncate_gives_truncated_normal_with_note():
    p = UncertainParameter("MEPED.mass", {"dist": "normal", "mean": 2.0, "std": 0.3},
                           target="unit:MEPED.mass", mode="value", truncate=True)
    assert isinstance(p.distribution, TruncatedNormal)
    assert p.distribution.support == (0.0, math.inf)
    # removed mass = Phi(-2/0.3) = 1.3e-11, quoted in percent
    assert "truncated to the bounds" in p.note and "1.31e-09 %" in p.note


def test_heavy_truncation_warns_with_mean_shift():
    # normal(1, 0.6) on [0, inf): removes Phi(-1/0.6) = 4.78 % -> warned
    with pytest.warns(UserWarning, match=r"4\.78 %"):
        p = UncertainParameter("f", {"dist": "normal", "mean": 1.0, "std": 0.6},
                               target="carrier.frequency[0]", mode="factor", truncate=True)
    # truncated-normal mean mu + sigma phi(a)/(1 - Phi(a)), a = -1/0.6
    a = -1 / 0.6
    assert p.distribution.mean == pytest.approx(1 + 0.6 * stats.norm.pdf(a) / stats.norm.sf(a), rel=1e-9)


def test_nominal_outside_bounds_is_an_error():
    with pytest.raises(InputError) as err:
        UncertainParameter("z", LogNormal(0.02, 0.3), target="unit:A.damping[0]", mode="value",
                           nominal=-0.01)
    assert "nominal" in str(err.value) and "-0.01" in str(err.value)


def test_mode_defaults():
    f = UncertainParameter("k", LogNormal(1.0, 0.1), target="carrier.stiffness", mode="factor")
    o = UncertainParameter("l", {"dist": "normal", "mean": 0.0, "std": 1.0},
                           target="excitation.level_db", mode="offset_db")
    assert f.nominal == 1.0 and f.bounds == (0.0, math.inf)
    assert o.nominal == 0.0 and o.bounds == (-math.inf, math.inf)  # a dB offset may be negative


@pytest.mark.parametrize("kwargs, field, value", [
    ({"mode": "scale"}, "mode", "scale"),
    ({"target": " "}, "target", "' '"),
    ({"name": "bad name"}, "name", "bad name"),
    ({"bounds": (2.0, 1.0)}, "bounds", "(2.0, 1.0)"),
    ({"nominal": float("nan")}, "nominal", "nan"),
])
def test_bad_parameter_fields(kwargs, field, value):
    args = {"name": "p", "distribution": LogNormal(1.0, 0.1), "target": "carrier.x", "mode": "factor"}
    args.update(kwargs)
    with pytest.raises(InputError) as err:
        UncertainParameter(**args)
    assert field in str(err.value) and value in str(err.value)


def test_duplicate_names_refused():
    p = _params()
    with pytest.raises(InputError, match="MEPED.q"):
        ParameterSpace([p[0], p[1], p[1]])


@pytest.mark.parametrize("corr, expect", [
    ([[1, 0.5], [0.4, 1]], "symmetric"),
    ([[1, 0.5], [0.5, 0.9]], "diagonal"),
    ([[1, 1.2], [1.2, 1]], "[-1, 1]"),
    ([[1, 0.5, 0.5]], "shape"),
])
def test_bad_correlation(corr, expect):
    with pytest.raises(InputError, match=re.escape(expect)):
        ParameterSpace(_params()[:2], correlation=corr)


def test_inconsistent_correlations_not_positive_definite():
    # rho12 = rho13 = 0.9 but rho23 = -0.9 is impossible: an eigenvalue is negative
    r = [[1, 0.9, 0.9], [0.9, 1, -0.9], [0.9, -0.9, 1]]
    with pytest.raises(InputError, match="positive definite"):
        ParameterSpace(_params()[:3], correlation=r)


def test_correlation_dataframe_reordered_by_name():
    p = _params()[:2]
    names = [p[1].name, p[0].name]
    frame = pd.DataFrame([[1, 0.3], [0.3, 1]], index=names, columns=names)
    assert ParameterSpace(p, correlation=frame).correlation_matrix[0, 1] == 0.3


def test_groups_validation_and_salib_problem():
    p = _params()
    groups = {"carrier": ["carrier.stiffness_factor"],
              "MEPED": ["MEPED.q", "MEPED.mass_factor"],
              "excitation": ["excitation.level_db"]}
    s = ParameterSpace(p, groups=groups)
    assert s.to_salib_problem() == {
        "num_vars": 4,
        "names": [q.name for q in p],
        "bounds": [[0.0, 1.0]] * 4,
        "groups": ["carrier", "MEPED", "MEPED", "excitation"],
    }
    with pytest.raises(InputError, match="excitation.level_db"):  # left out of every group
        ParameterSpace(p, groups={"a": [q.name for q in p[:3]]})
    with pytest.raises(InputError, match="exactly one group"):
        ParameterSpace(p, groups={"a": [q.name for q in p], "b": ["MEPED.q"]})


# ---------------------------------------------------------------------------
# designs
# ---------------------------------------------------------------------------
SIZES = {"monte_carlo": 500, "lhs": 500, "sobol_qmc": 512, "saltelli": 64, "morris": 20}


@pytest.mark.parametrize("method", METHODS)
def test_values_respect_bounds_and_support(space, method):
    d = make_design(space, method, SIZES[method], seed=11)
    assert d.values.shape == (expected_rows(space, method, SIZES[method]), 4)
    for j, p in enumerate(space.parameters):
        lo, hi = p.bounds
        s_lo, s_hi = p.distribution.support
        col = d.values[:, j]
        assert np.all(np.isfinite(col))
        assert col.min() >= max(lo, s_lo) and col.max() <= min(hi, s_hi)


@pytest.mark.parametrize("method", METHODS)
def test_seed_reproducibility(space, method):
    a = make_design(space, method, SIZES[method], seed=5)
    b = make_design(space, method, SIZES[method], seed=5)
    c = make_design(space, method, SIZES[method], seed=6)
    assert np.array_equal(a.values, b.values) and a.fingerprint() == b.fingerprint()
    assert not np.array_equal(a.values, c.values) and a.fingerprint() != c.fingerprint()


def test_monte_carlo_is_default_rng_stream(space):
    # documented behaviour: unit = numpy.random.default_rng(seed).random((n, k))
    d = make_design(space, "monte_carlo", 50, seed=3)
    assert np.array_equal(d.unit, np.random.default_rng(3).random((50, 4)))


def test_monte_carlo_moments(space):
    # 5 standard errors of the sample mean, std/sqrt(n)
    n = 40_000
    d = make_design(space, "monte_carlo", n, seed=8)
    for j, p in enumerate(space.parameters):
        dist = p.distribution
        assert abs(d.values[:, j].mean() - dist.mean) < 5 * dist.std / math.sqrt(n)


def test_lhs_one_point_per_stratum(space):
    n = 97
    d = make_design(space, "lhs", n, seed=2)
    strata = np.floor(d.unit * n).astype(int)
    for j in range(4):
        assert sorted(strata[:, j]) == list(range(n))


def test_sobol_qmc_power_of_two_is_balanced(space):
    # a scrambled Sobol' set of 2^m points has one point per 1/2^m interval in each coordinate
    d = make_design(space, "sobol_qmc", 64, seed=4)
    for j in range(4):
        assert sorted(np.floor(d.unit[:, j] * 64).astype(int)) == list(range(64))


def test_sobol_qmc_warns_when_not_power_of_two(space):
    with pytest.warns(UserWarning, match="not a power of two"):
        d = make_design(space, "sobol_qmc", 50, seed=4)
    assert d.n_samples == 50
    # the 50 points are the first 50 of the 64-point set (the sequence's order)
    assert np.array_equal(d.unit, make_design(space, "sobol_qmc", 64, seed=4).unit[:50])


@pytest.mark.parametrize("second, rows", [(False, 16 * (4 + 2)), (True, 16 * (2 * 4 + 2))])
def test_saltelli_rows_and_structure(space, second, rows):
    d = make_design(space, "saltelli", 16, seed=9, calc_second_order=second)
    assert d.n_samples == rows and d.n_base == 16 and d.calc_second_order is second
    # Saltelli's scheme, block of each base point: A, then A with column j from B
    # (j = 0..k-1), [then B with column j from A], then B
    k = 4
    block = d.unit.reshape(16, -1, k)
    a, b = block[:, 0], block[:, -1]
    for j in range(k):
        ab = block[:, 1 + j]
        expected = a.copy()
        expected[:, j] = b[:, j]
        assert np.array_equal(ab, expected)


def test_saltelli_groups_count_groups(space):
    s = ParameterSpace(space.parameters, groups={"g1": [p.name for p in space.parameters[:3]],
                                                 "g2": [space.parameters[3].name]})
    d = make_design(s, "saltelli", 8, seed=1)
    assert d.n_samples == 8 * (2 + 2)  # k = number of groups = 2


def test_saltelli_needs_power_of_two(space):
    with pytest.raises(InputError) as err:
        make_design(space, "saltelli", 100, seed=1)
    msg = str(err.value)
    assert "100" in msg and "64" in msg and "128" in msg


def test_morris_grid_and_one_at_a_time_steps(space):
    p = 4
    d = make_design(space, "morris", 10, seed=7, num_levels=p)
    assert d.n_samples == 10 * (4 + 1)
    # grid moved to the centres of p equiprobable strata
    assert set(np.round(d.unit.ravel() * p - 0.5, 12)) <= {0.0, 1.0, 2.0, 3.0}
    # each trajectory changes one parameter per step by SALib's delta p/(2(p-1)) in
    # grid units, i.e. (p/(2(p-1)))*(p-1)/p = 1/2 after the remap
    steps = np.diff(d.unit.reshape(10, 5, 4), axis=1)
    changed = np.count_nonzero(np.abs(steps) > 1e-12, axis=2)
    assert np.all(changed == 1)
    np.testing.assert_allclose(np.abs(steps).sum(axis=2), 0.5, atol=1e-12)


def test_copula_reproduces_target_correlation():
    p = _params()
    r = np.array([[1.0, 0.7, 0.0, -0.3], [0.7, 1.0, 0.2, 0.0], [0.0, 0.2, 1.0, 0.0], [-0.3, 0.0, 0.0, 1.0]])
    s = ParameterSpace(p, correlation=r)
    n = 20_000
    d = make_design(s, "monte_carlo", n, seed=12)
    scores = np.column_stack([stats.norm.ppf(q.distribution.cdf(d.values[:, j])) for j, q in enumerate(p)])
    emp = np.corrcoef(scores, rowvar=False)
    # SE of a Pearson correlation of normals ~ (1 - rho^2)/sqrt(n); 5 SE (+ 1e-3 for rho = 0)
    tol = 5 * (1 - r**2) / math.sqrt(n) + 1e-3
    assert np.all(np.abs(emp - r) <= tol)
    # Spearman of the values = (6/pi) arcsin(rho/2) for a Gaussian copula (SE <~ 1/sqrt(n))
    rho_s = stats.spearmanr(d.values[:, 0], d.values[:, 1]).statistic
    assert abs(rho_s - 6 / math.pi * math.asin(0.35)) < 5 / math.sqrt(n)


@pytest.mark.parametrize("method", ["saltelli", "morris"])
def test_copula_refused_for_sensitivity_designs(method):
    s = ParameterSpace(_params()[:2], correlation=[[1, 0.5], [0.5, 1]])
    with pytest.raises(InputError) as err:
        make_design(s, method, 8, seed=1)
    assert "independent" in str(err.value) and "common factor" in str(err.value)


def test_csv_round_trip_and_tamper_detection(space, tmp_path):
    d = make_design(space, "saltelli", 8, seed=3)
    path = d.to_csv(tmp_path / "design.csv")
    back = SampleDesign.from_csv(path)
    assert np.array_equal(back.values, d.values) and np.array_equal(back.unit, d.unit)
    assert back.fingerprint() == d.fingerprint() and back.names == d.names
    assert (back.method, back.seed, back.n_base, back.calc_second_order) == ("saltelli", 3, 8, False)
    frame = pd.read_csv(path, comment="#", index_col="sample")
    assert list(frame.columns[:4]) == list(space.names) and list(frame.index) == list(range(48))
    text = path.read_text().splitlines()
    row = text[4].split(",")
    row[1] = repr(float(row[1]) * 1.01)
    text[4] = ",".join(row)
    path.write_text("\n".join(text) + "\n")
    with pytest.raises(InputError, match="fingerprint"):
        SampleDesign.from_csv(path)


def test_csv_text_is_pandas_to_csv_character_for_character(space):
    # the rows are formatted without pandas (2.4x faster on the main study's Sobol' design); the
    # reference is pandas' to_csv with float_format "%.17g", as the files were written before:
    # values of every magnitude, signs, -0.0, integer-valued floats, 17 digits that need them
    d = make_design(space, "saltelli", 8, seed=3)
    values = np.array(d.values)
    values[0, :4] = [1e-300, -2.5e300, -0.0, 3.0]
    values[1, :4] = [0.1, 1 / 3, -7.000000000000001, 123456789012345678.0]
    object.__setattr__(d, "values", values)
    frame = d.to_frame()
    unit = pd.DataFrame(d.unit, columns=[f"u:{n}" for n in d.names], index=frame.index)
    reference = pd.concat([frame, unit], axis=1).to_csv(float_format="%.17g", lineterminator="\n")
    text = d.to_csv_text()
    assert text.endswith(reference) and text[: -len(reference)].count("\n") == 3  # 3 comment lines
    assert "\n0,1e-300,-2.5000000000000001e+300,-0,3," in text and "\n1,0.10000000000000001,0.33333333333333331," in text
    values[2, 0] = np.nan  # pandas writes NaN as an empty field: the text goes through pandas
    reference = pd.concat([d.to_frame(), unit], axis=1).to_csv(float_format="%.17g", lineterminator="\n")
    assert d.to_csv_text().endswith(reference) and "\n2,," in reference


def test_design_arrays_are_read_only(space):
    d = make_design(space, "lhs", 10, seed=1)
    with pytest.raises(ValueError):
        d.values[0, 0] = 0.0


@pytest.mark.parametrize("kwargs, text", [
    ({"method": "halton"}, "halton"),
    ({"n": 0}, "'n' = 0"),
    ({"seed": -1}, "'seed' = -1"),
    ({"seed": None}, "'seed' = None"),
    ({"scramble": False, "method": "monte_carlo"}, "scramble"),
    ({"method": "morris", "num_levels": 3}, "num_levels"),
])
def test_bad_design_requests(space, kwargs, text):
    args = {"method": "lhs", "n": 8, "seed": 1}
    args.update(kwargs)
    with pytest.raises(InputError) as err:
        make_design(space, **args)
    assert text in str(err.value)


def test_transform_checks_shape(space):
    with pytest.raises(ShapeError, match=r"\(n, 4\)"):
        space.transform(np.zeros((3, 2)))
