"""Sobol' indices from a Saltelli design: SALib for one output, vectorized for many.

Design and row order
--------------------
The design is :func:`SALib.sample.sobol.sample` (``calc_second_order=False``
by default): ``N`` blocks of ``k + 2`` rows ``[A_i, AB_i^(1), ..., AB_i^(k), B_i]``
(``2k + 2`` rows with second order, the ``BA`` rows between ``AB`` and ``B``),
``k`` the number of parameters or, with ``problem["groups"]``, the number of
groups. With a grouped design every function here returns *group* indices,
one row per group name (SALib's convention).

Estimator (identical to SALib 1.6 ``SALib/analyze/sobol.py``)
----------------------------------------------------------
For one output column ``Y`` (all ``n_rows`` rows):

1. ``Y <- (Y - mean(Y)) / std(Y)`` over all rows (ddof = 0);
2. ``V = var([A; B])`` (ddof = 0, the 2N rows of A and B only);
3. first order (Saltelli et al. 2010): ``S1_j = mean(B (AB_j - A)) / V``;
4. total (Jansen 1999): ``ST_j = mean((A - AB_j)^2) / (2 V)``;
5. bootstrap: ``r = numpy.random.default_rng(seed).integers(N, size=(N, R))``
   (R = ``num_resamples``; the same index matrix for every parameter and, here,
   every output column), the estimators 2-4 recomputed on the rows ``r[:, b]``
   for each resample b, and ``conf = z * std_b(estimate_b, ddof=1)`` with
   ``z = norm.ppf(0.5 + conf_level / 2)``. ``conf`` is the half-width of the
   interval ``estimate +/- conf``.

The vectorized estimator writes the bootstrap means as a product with the
``(N, R)`` matrix of resampling counts, ``mean_b(x[r[:, b]]) = (W.T @ x)[b] / N``,
so all output columns are done by BLAS in one pass, chunked over columns.
Because it draws ``r`` exactly as SALib does, point estimates AND confidence
intervals equal SALib's to rounding (tested to 1e-12) for any integer
``seed != 0``; SALib treats ``seed=0`` (falsy) as "unseeded", so 0 is refused.

Deliberate departure: an output column that is constant (``std(Y) == 0``, e.g.
a channel with no response) gives NaN indices and a
:class:`ConstantOutputWarning`, where SALib would divide by zero.
Negative first-order estimates are kept as they are, never clipped.

Honest intervals for QMC designs: randomized-QMC replicates
-----------------------------------------------------------
The bootstrap above resamples the N base rows as if they were independent. The rows of a
scrambled Sobol'/Saltelli design are not: they are balanced on purpose, and the estimator's error
is far smaller than the bootstrap spread (on the G-function, half-widths of 0.03 against errors
of 3e-5). :func:`sobol_indices_replicated` takes R independently scrambled designs of the same N
(:func:`impmob_uq.uq.sampling.make_replicated_designs`) instead. Replicate 0 is the study's own
design and gives the point estimates (so they are those of :func:`sobol_indices_vectorized` on
that design, bit for bit); replicates 1 ... R-1 are independent of it and of each other, and
their spread ``s`` (ddof = 1) estimates the standard deviation of a one-design estimate. Then
``(S_0 - S) / s`` follows Student's t with R - 2 degrees of freedom (exactly, for a normal
estimator; RQMC estimators are close to normal), and the half-width is
``t_{R-2}((1 + conf_level) / 2) * s``. It costs R times the model runs of one design.
Coverage is checked by simulation on Ishigami and the G-function (tests/test_qmc_intervals.py).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd
from scipy.stats import norm
from scipy.stats import t as student_t

from impmob_uq.errors import InputError, ShapeError

__all__ = [
    "DEFAULT_SEED",
    "ConstantOutputWarning",
    "SobolResult",
    "SobolConvergence",
    "sobol_indices",
    "sobol_indices_vectorized",
    "sobol_indices_replicated",
    "INTERVALS",
    "ranking_table",
    "sobol_convergence",
    "widest_top_interval",
    "needs_more_samples",
    "SaltelliAccumulator",
    "sobol_indices_streamed_replicated",
]

#: interval kinds: randomized-QMC replicates (the default for scrambled designs) or SALib's bootstrap
INTERVALS = ("replicates", "bootstrap")

#: Default bootstrap seed (any non-zero integer; SALib ignores seed=0).
DEFAULT_SEED = 20240917

_EPS = np.finfo(float).eps


class ConstantOutputWarning(UserWarning):
    """An output column is constant over the design; its indices are NaN."""


def _factor_names(problem) -> list:
    """Parameter names, or group names for a grouped problem (SALib order)."""
    if not isinstance(problem, dict) or "names" not in problem or "num_vars" not in problem:
        raise InputError(
            "problem: expected a SALib problem dict with 'num_vars', 'names' and 'bounds'"
        )
    groups = problem.get("groups")
    if groups:
        if len(groups) != problem["num_vars"]:
            raise InputError(
                f"problem['groups']: {len(groups)} entries; expected num_vars = {problem['num_vars']}"
            )
        return list(pd.unique(np.asarray(groups)))
    return list(problem["names"])


def _check_options(conf_level, num_resamples, seed):
    if not 0 < conf_level < 1:
        raise InputError(f"conf_level = {conf_level!r}: expected a fraction between 0 and 1")
    if int(num_resamples) != num_resamples or num_resamples < 2:
        raise InputError(f"num_resamples = {num_resamples!r}: expected an integer >= 2")
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed == 0:
        raise InputError(
            f"seed = {seed!r}: expected a non-zero integer (SALib treats 0 and None as unseeded, "
            "which makes the confidence intervals irreproducible)"
        )


def _n_base(n_rows: int, k: int, calc_second_order: bool) -> tuple[int, int]:
    step = 2 * k + 2 if calc_second_order else k + 2
    if n_rows == 0 or n_rows % step:
        raise ShapeError(
            f"Y: {n_rows} rows; expected a multiple of {step} = "
            f"{'2k+2' if calc_second_order else 'k+2'} for k={k} "
            f"{'groups' if k else 'parameters'} (SALib Saltelli design, "
            f"calc_second_order={calc_second_order})"
        )
    return n_rows // step, step


def sobol_indices(
    Y,
    problem,
    calc_second_order=False,
    conf_level=0.95,
    num_resamples=100,
    seed=DEFAULT_SEED,
) -> pd.DataFrame:
    """Sobol' indices of one scalar output with :func:`SALib.analyze.sobol.analyze`.

    Parameters
    ----------
    Y : array_like, shape (n_rows,)
        Output at the rows of a :func:`SALib.sample.sobol.sample` design, in
        SALib's row order; ``n_rows = N (k + 2)`` or ``N (2k + 2)`` with
        second order (k = number of parameters, or of groups).
    problem : dict
        SALib problem (``num_vars``, ``names``, ``bounds``, optional ``groups``).
    calc_second_order : bool
        Whether the design has the second-order ``BA`` rows; then S2 is returned.
    conf_level : float
        Confidence level of the bootstrap intervals [-].
    num_resamples : int
        Number of bootstrap resamples.
    seed : int
        Non-zero bootstrap seed.

    Returns
    -------
    pandas.DataFrame
        Columns ``parameter, S1, S1_conf, ST, ST_conf`` (one row per parameter
        or group; ``*_conf`` are half-widths at ``conf_level``), plus, with
        second order, ``S2_<name>`` and ``S2_conf_<name>`` for every other
        factor (upper triangle of SALib's S2 matrix, NaN elsewhere).
    """
    from SALib.analyze import sobol as salib_sobol

    names = _factor_names(problem)
    _check_options(conf_level, num_resamples, seed)
    y = np.asarray(Y, dtype=float)
    if y.ndim != 1:
        raise ShapeError(
            f"Y: shape {y.shape}; expected one output column (use sobol_indices_vectorized)"
        )
    _n_base(y.shape[0], len(names), calc_second_order)
    if not np.all(np.isfinite(y)):
        raise InputError("Y: contains NaN or inf; expected finite model outputs")
    if np.ptp(y) == 0:
        warnings.warn(
            "Y is constant over the design; Sobol' indices are undefined (NaN)",
            ConstantOutputWarning,
            stacklevel=2,
        )
        df = pd.DataFrame({"parameter": names})
        for col in ("S1", "S1_conf", "ST", "ST_conf"):
            df[col] = np.nan
        return df
    si = salib_sobol.analyze(
        dict(problem),
        y,
        calc_second_order=calc_second_order,
        num_resamples=int(num_resamples),
        conf_level=conf_level,
        seed=int(seed),
    )
    df = pd.DataFrame(
        {
            "parameter": names,
            "S1": np.asarray(si["S1"], float),
            "S1_conf": np.asarray(si["S1_conf"], float),
            "ST": np.asarray(si["ST"], float),
            "ST_conf": np.asarray(si["ST_conf"], float),
        }
    )
    if calc_second_order:
        for j, name in enumerate(names):
            df[f"S2_{name}"] = np.asarray(si["S2"], float)[:, j]
        for j, name in enumerate(names):
            df[f"S2_conf_{name}"] = np.asarray(si["S2_conf"], float)[:, j]
    return df


@dataclass(frozen=True)
class SobolResult:
    """First-order and total Sobol' indices of every output column.

    Attributes
    ----------
    names : tuple of str
        Parameter names (group names for a grouped design), length k.
    S1, S1_conf, ST, ST_conf : ndarray, shape (k, *trailing)
        Indices and bootstrap half-widths at ``conf_level`` [-]; NaN for
        constant output columns.
    n_base : int
        Number N of base rows (Saltelli blocks).
    conf_level : float
    num_resamples : int
    seed : int
    grouped : bool
        True when the indices are group indices.
    label : str
    interval : {"bootstrap", "replicates"}
        How ``*_conf`` was obtained (bootstrap over rows, or the spread of independent
        scramblings; then ``num_resamples`` and ``seed`` are unused, 0).
    replicates : int
        Number R of independently scrambled designs (1 for the bootstrap).
    S2, S2_conf : ndarray, shape (k, k, *trailing), optional
        Second-order indices (Saltelli 2002, SALib's estimator) and their half-widths, in the
        upper triangle (``S2[j, l]``, j < l; NaN elsewhere, as SALib); only from
        :class:`SaltelliAccumulator` with second order.
    """

    names: tuple
    S1: np.ndarray
    S1_conf: np.ndarray
    ST: np.ndarray
    ST_conf: np.ndarray
    n_base: int
    conf_level: float
    num_resamples: int
    seed: int
    grouped: bool
    label: str
    interval: str = "bootstrap"
    replicates: int = 1
    S2: np.ndarray | None = None
    S2_conf: np.ndarray | None = None


def _resample_counts(n_base: int, num_resamples: int, seed: int) -> np.ndarray:
    """(N, R) counts W[m, b] of row m in resample b, with SALib's draw of r."""
    r = np.random.default_rng(seed).integers(n_base, size=(n_base, num_resamples))
    counts = np.zeros((n_base, num_resamples))
    np.add.at(counts, (r, np.arange(num_resamples)[None, :]), 1.0)
    return counts, np.unique(r)


def _chunk_indices(C, N, k, R, max_bytes):
    per_col = 8 * (N * (2 * k + 6) + R * (2 * k + 4))
    size = max(1, int(max_bytes // per_col))
    return [slice(i, min(i + size, C)) for i in range(0, C, size)]


def _warn_constant(constant_cols: int, n_cols: int) -> None:
    if constant_cols:
        warnings.warn(f"{constant_cols} of {n_cols} output column(s) are constant over the design; "
                      "their Sobol' indices are NaN", ConstantOutputWarning, stacklevel=3)


def _label(problem, n_base: int, k: int, interval: str) -> str:
    grouped = bool(problem.get("groups"))
    return (f"Sobol' {'group ' if grouped else ''}indices S1 (Saltelli 2010) and ST (Jansen), "
            f"N={n_base} base rows, {k} {'groups' if grouped else 'parameters'}, {interval}")


def sobol_indices_vectorized(
    Y,
    problem,
    conf_level=0.95,
    num_resamples=100,
    seed=DEFAULT_SEED,
    *,
    calc_second_order=False,
    max_chunk_bytes=64e6,
) -> SobolResult:
    """S1 and ST with bootstrap intervals for every trailing column of ``Y`` at once.

    Equal, column by column, to :func:`SALib.analyze.sobol.analyze` with the
    same ``seed`` (point estimates and intervals; see the module docstring).

    Parameters
    ----------
    Y : array_like, shape (n_rows, *trailing)
        Outputs at the rows of a SALib Saltelli design (e.g. trailing =
        (n_freq, n_channels) of PSD values). Rows in SALib's order.
    problem : dict
        SALib problem; with ``groups`` the result holds group indices.
    conf_level : float
        Confidence level of the intervals [-].
    num_resamples : int
        Number of bootstrap resamples R.
    seed : int
        Non-zero bootstrap seed (same meaning as SALib's).
    calc_second_order : bool
        True if the design includes the second-order rows (``2k + 2`` per block);
        only S1 and ST are computed either way.
    max_chunk_bytes : float
        Upper bound of the temporary memory per chunk of columns [bytes].

    Returns
    -------
    SobolResult
        Arrays of shape ``(k, *trailing)``.
    """
    names = _factor_names(problem)
    _check_options(conf_level, num_resamples, seed)
    k = len(names)
    Yarr = np.asarray(Y, dtype=float)
    if Yarr.ndim == 0:
        raise ShapeError("Y: got a scalar; expected outputs with design rows along axis 0")
    N, step = _n_base(Yarr.shape[0], k, calc_second_order)
    if not np.all(np.isfinite(Yarr)):
        raise InputError("Y: contains NaN or inf; expected finite model outputs")
    trailing = Yarr.shape[1:]
    Y2 = Yarr.reshape(Yarr.shape[0], -1)
    C = Y2.shape[1]
    R = int(num_resamples)
    z = norm.ppf(0.5 + conf_level / 2)
    counts, drawn = _resample_counts(N, R, int(seed))
    Wt = counts.T / N  # (R, N): bootstrap mean operator

    out = {key: np.full((k, C), np.nan) for key in ("S1", "S1_conf", "ST", "ST_conf")}
    constant_cols = 0
    for sl in _chunk_indices(C, N, k, R, max_chunk_bytes):
        Yc = Y2[:, sl]
        c = Yc.shape[1]
        std = Yc.std(axis=0)
        ok = std > 0
        with np.errstate(invalid="ignore", divide="ignore"):
            Yn = (Yc - Yc.mean(axis=0)) / std
        A = Yn[0::step]
        B = Yn[step - 1 :: step]
        AB = np.stack([Yn[j + 1 :: step] for j in range(k)])  # (k, N, c)
        AandB = np.concatenate([A, B], axis=0)
        ok &= np.ptp(AandB, axis=0) > _EPS
        constant_cols += int(np.count_nonzero(~ok))

        # point estimates, written as SALib writes them
        var = np.var(AandB, axis=0)
        good = var > _EPS
        with np.errstate(invalid="ignore", divide="ignore"):
            s1 = np.where(good, np.mean(B * (AB - A), axis=1) / var, 0.0)
            st = np.where(good, 0.5 * np.mean((A - AB) ** 2, axis=1) / var, 0.0)

        # bootstrap via resampling counts: one matmul for all terms and columns
        centre = AandB.mean(axis=0)
        Ac, Bc = A - centre, B - centre
        terms = np.concatenate(
            [Ac, Bc, Ac**2, Bc**2, (B * (AB - A)).transpose(1, 0, 2).reshape(N, k * c),
             ((A - AB) ** 2).transpose(1, 0, 2).reshape(N, k * c)],
            axis=1,
        )
        M = Wt @ terms  # (R, (4 + 2k) c)
        mA, mB, mA2, mB2 = (M[:, i * c : (i + 1) * c] for i in range(4))
        num1 = M[:, 4 * c : (4 + k) * c].reshape(R, k, c)
        numT = 0.5 * M[:, (4 + k) * c :].reshape(R, k, c)
        mean_b = 0.5 * (mA + mB)
        var_b = 0.5 * (mA2 + mB2) - mean_b**2  # (R, c)
        good_b = (var_b > _EPS)[:, None, :]
        with np.errstate(invalid="ignore", divide="ignore"):
            s1_b = np.where(good_b, num1 / var_b[:, None, :], 0.0)
            st_b = np.where(good_b, numT / var_b[:, None, :], 0.0)
        # SALib sets the interval to 0 if the resampled A, B values are all equal
        varied = np.ptp(np.concatenate([A[drawn], B[drawn]], axis=0), axis=0) != 0.0
        s1_conf = np.where(varied, z * s1_b.std(axis=0, ddof=1), 0.0)
        st_conf = np.where(varied, z * st_b.std(axis=0, ddof=1), 0.0)

        for key, val in (("S1", s1), ("S1_conf", s1_conf), ("ST", st), ("ST_conf", st_conf)):
            out[key][:, sl] = np.where(ok, val, np.nan)

    _warn_constant(constant_cols, C)
    label = _label(problem, N, k, f"{100 * conf_level:g}% bootstrap half-widths (R={R}, seed={seed})")
    shaped = {key: val.reshape((k,) + trailing) for key, val in out.items()}
    return SobolResult(
        tuple(names),
        shaped["S1"],
        shaped["S1_conf"],
        shaped["ST"],
        shaped["ST_conf"],
        N,
        float(conf_level),
        R,
        int(seed),
        bool(problem.get("groups")),
        label,
    )


def _point_estimates(Y2: np.ndarray, k: int, step: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """S1, ST (k, C) and the non-constant mask (C,) of a 2-D output block, as SALib computes them
    (the same arithmetic as the point estimates of :func:`sobol_indices_vectorized`)."""
    std = Y2.std(axis=0)
    ok = std > 0
    with np.errstate(invalid="ignore", divide="ignore"):
        Yn = (Y2 - Y2.mean(axis=0)) / std
    A = Yn[0::step]
    B = Yn[step - 1 :: step]
    AB = np.stack([Yn[j + 1 :: step] for j in range(k)])
    AandB = np.concatenate([A, B], axis=0)
    ok &= np.ptp(AandB, axis=0) > _EPS
    var = np.var(AandB, axis=0)
    good = var > _EPS
    with np.errstate(invalid="ignore", divide="ignore"):
        s1 = np.where(good, np.mean(B * (AB - A), axis=1) / var, 0.0)
        st = np.where(good, 0.5 * np.mean((A - AB) ** 2, axis=1) / var, 0.0)
    return s1, st, ok


def sobol_indices_replicated(
    Y_replicates,
    problem,
    conf_level=0.95,
    *,
    calc_second_order=False,
    max_chunk_bytes=64e6,
) -> SobolResult:
    """S1 and ST with randomized-QMC replicate intervals for every trailing column of ``Y``.

    Parameters
    ----------
    Y_replicates : sequence of array_like, each of shape (n_rows, *trailing)
        Outputs on R >= 3 independently scrambled Saltelli designs of the same base size N
        (:func:`impmob_uq.uq.sampling.make_replicated_designs`), replicate 0 first.
    problem : dict
        SALib problem; with ``groups`` the result holds group indices.
    conf_level : float
        Confidence level of the intervals [-].
    calc_second_order : bool
        True if the designs include the second-order rows.
    max_chunk_bytes : float
        Upper bound of the temporary memory per chunk of columns [bytes].

    Returns
    -------
    SobolResult
        ``S1``, ``ST`` from replicate 0 (equal to :func:`sobol_indices_vectorized` on it);
        ``S1_conf``, ``ST_conf`` = ``t_{R-2}((1 + conf_level)/2) * s``, ``s`` the standard
        deviation (ddof = 1) of the estimates of replicates 1 ... R-1 (module docstring);
        ``interval = "replicates"``.
    """
    names = _factor_names(problem)
    if not 0 < conf_level < 1:
        raise InputError(f"conf_level = {conf_level!r}: expected a fraction between 0 and 1")
    reps = [np.asarray(y, dtype=float) for y in Y_replicates]
    R = len(reps)
    if R < 3:
        raise InputError(
            f"Y_replicates: {R} replicate(s); expected at least 3 independently scrambled designs "
            "(replicate 0 for the estimate, two or more for its spread)"
        )
    k = len(names)
    shape = reps[0].shape
    if reps[0].ndim == 0:
        raise ShapeError("Y_replicates[0]: got a scalar; expected outputs with design rows along axis 0")
    for i, y in enumerate(reps):
        if y.shape != shape:
            raise ShapeError(f"Y_replicates[{i}]: shape {y.shape}; expected {shape} (the same design size)")
        if not np.all(np.isfinite(y)):
            raise InputError(f"Y_replicates[{i}]: contains NaN or inf; expected finite model outputs")
    N, step = _n_base(shape[0], k, calc_second_order)
    trailing = shape[1:]
    flat = [y.reshape(shape[0], -1) for y in reps]
    C = flat[0].shape[1]
    tq = float(student_t.ppf(0.5 + conf_level / 2, R - 2))
    out = {key: np.full((k, C), np.nan) for key in ("S1", "S1_conf", "ST", "ST_conf")}
    constant_cols = 0
    size = max(1, int(max_chunk_bytes // (8 * shape[0] * 3 + 8 * k * R * 2)))
    for start in range(0, C, size):
        sl = slice(start, min(start + size, C))
        est = [_point_estimates(y[:, sl], k, step) for y in flat]
        ok = np.logical_and.reduce([e[2] for e in est])
        constant_cols += int(np.count_nonzero(~est[0][2]))
        for key, i in (("S1", 0), ("ST", 1)):
            others = np.stack([e[i] for e in est[1:]])  # (R-1, k, c)
            out[key][:, sl] = np.where(est[0][2], est[0][i], np.nan)
            out[key + "_conf"][:, sl] = np.where(ok, tq * others.std(axis=0, ddof=1), np.nan)
    _warn_constant(constant_cols, C)
    label = _label(problem, N, k, f"{100 * conf_level:g}% randomized-QMC half-widths (t with {R - 2} dof "
                   f"over R={R} independently scrambled designs)")
    shaped = {key: val.reshape((k,) + trailing) for key, val in out.items()}
    return SobolResult(tuple(names), shaped["S1"], shaped["S1_conf"], shaped["ST"], shaped["ST_conf"], N,
                       float(conf_level), 0, 0, bool(problem.get("groups")), label, "replicates", R)


def _column(arr: np.ndarray, output) -> np.ndarray:
    output = () if output is None else (output if isinstance(output, tuple) else (output,))
    try:
        return arr[(slice(None),) + output]
    except IndexError:
        raise InputError(
            f"output = {output!r}: not an index into the output shape {arr.shape[1:]}"
        ) from None


def ranking_table(result: SobolResult, output=()) -> pd.DataFrame:
    """Parameters of one output ranked by total index, with intervals and flags.

    Parameters
    ----------
    result : SobolResult
    output : tuple of int
        Index into the trailing output shape (e.g. ``(i_freq, i_channel)``);
        ``()`` for a scalar output.

    Returns
    -------
    pandas.DataFrame
        Rows by decreasing ST (NaN last): ``rank, parameter, ST, ST_conf,
        ST_low, ST_high, S1, S1_conf, S1_low, S1_high, ci_includes_zero``
        (the ST interval reaches 0: not distinguishable from inert),
        ``S1_ci_includes_zero``, ``negative_S1`` (S1 estimate < 0, kept
        unclipped: a sign of too few samples or of an inert parameter).
    """
    st, stc = _column(result.ST, output), _column(result.ST_conf, output)
    s1, s1c = _column(result.S1, output), _column(result.S1_conf, output)
    if st.ndim != 1:
        raise InputError(
            f"output = {output!r}: selects {st.shape[1:]} columns; expected one output column"
        )
    df = pd.DataFrame(
        {
            "parameter": list(result.names),
            "ST": st,
            "ST_conf": stc,
            "ST_low": st - stc,
            "ST_high": st + stc,
            "S1": s1,
            "S1_conf": s1c,
            "S1_low": s1 - s1c,
            "S1_high": s1 + s1c,
            "ci_includes_zero": (st - stc) <= 0,
            "S1_ci_includes_zero": (s1 - s1c) <= 0,
            "negative_S1": s1 < 0,
        }
    )
    df = df.sort_values("ST", ascending=False, na_position="last", kind="stable")
    df.insert(0, "rank", np.arange(1, len(df) + 1))
    return df.reset_index(drop=True)


@dataclass(frozen=True)
class SobolConvergence:
    """Sobol' indices re-estimated on nested prefixes of one Saltelli design.

    Attributes
    ----------
    n_base : tuple of int
        Base sizes N analysed, increasing.
    results : tuple of SobolResult
        One result per N.
    """

    n_base: tuple
    results: tuple

    def table(self, output=()) -> pd.DataFrame:
        """Long table ``N, parameter, S1, S1_conf, ST, ST_conf, ST_width`` for one output.

        ``ST_width`` is the full interval width ``2 * ST_conf``.
        """
        rows = []
        for n, res in zip(self.n_base, self.results):
            df = ranking_table(res, output)
            df.insert(0, "N", n)
            rows.append(df[["N", "parameter", "S1", "S1_conf", "ST", "ST_conf"]])
        out = pd.concat(rows, ignore_index=True)
        out["ST_width"] = 2 * out["ST_conf"]
        return out


def sobol_convergence(
    Y,
    problem,
    n_base_values=None,
    conf_level=0.95,
    num_resamples=100,
    seed=DEFAULT_SEED,
    *,
    calc_second_order=False,
    min_n_base=16,
    replicates=None,
) -> SobolConvergence:
    """Indices and interval widths against N, from nested prefixes of one design.

    SALib's :func:`SALib.sample.sobol.sample` takes its N base points as the
    first N points of one scrambled Sobol' sequence (``scipy.stats.qmc.Sobol``
    with the given seed) and writes them block by block, so the first
    ``n (k + 2)`` rows of the design for N are exactly the design for n with
    the same sampling seed (checked in the tests). Each prefix is re-analysed
    with :func:`sobol_indices_vectorized`; no model run is repeated.

    Parameters
    ----------
    Y : array_like, shape (n_rows, *trailing)
        Outputs on the full design (N base rows).
    problem : dict
        SALib problem.
    n_base_values : sequence of int, optional
        Base sizes to analyse (each <= N). Default N, N/2, N/4, ... while the
        size stays an integer >= ``min_n_base``.
    conf_level, num_resamples, seed
        As in :func:`sobol_indices_vectorized`.
    calc_second_order : bool
        Layout of the design.
    min_n_base : int
        Smallest default base size.
    replicates : sequence of array_like, optional
        Outputs on the other independently scrambled designs (replicates 1 ... R-1, each the
        shape of ``Y``); then every prefix gets randomized-QMC replicate intervals
        (:func:`sobol_indices_replicated` on the same prefix of every replicate) instead of the
        bootstrap.

    Returns
    -------
    SobolConvergence
    """
    names = _factor_names(problem)
    Yarr = np.asarray(Y, dtype=float)
    N, step = _n_base(Yarr.shape[0], len(names), calc_second_order)
    if n_base_values is None:
        sizes, n = [], N
        while n >= min_n_base:
            sizes.append(n)
            if n % 2:
                break
            n //= 2
        sizes = sizes or [N]
    else:
        sizes = [int(n) for n in n_base_values]
        bad = [n for n in sizes if not 2 <= n <= N]
        if bad:
            raise InputError(f"n_base_values = {bad!r}: expected integers in 2..{N}")
    sizes = sorted(set(sizes))
    if replicates is not None:
        others = [np.asarray(y, dtype=float) for y in replicates]
        results = tuple(
            sobol_indices_replicated([Yarr[: n * step]] + [y[: n * step] for y in others], problem, conf_level,
                                     calc_second_order=calc_second_order)
            for n in sizes
        )
        return SobolConvergence(tuple(sizes), results)
    results = tuple(
        sobol_indices_vectorized(
            Yarr[: n * step],
            problem,
            conf_level,
            num_resamples,
            seed,
            calc_second_order=calc_second_order,
        )
        for n in sizes
    )
    return SobolConvergence(tuple(sizes), results)


def widest_top_interval(result: SobolResult, top=3, output=None) -> float:
    """Widest full interval width ``2 * ST_conf`` among the ``top`` largest ST.

    Parameters
    ----------
    result : SobolResult
    top : int
        Number of top-ranked parameters per output column considered.
    output : tuple of int, optional
        One output column; default all columns (widest over them). Constant
        (NaN) columns are ignored.

    Returns
    -------
    float
        Width [-]; NaN when every column is constant.
    """
    k = len(result.names)
    if int(top) != top or not 1 <= top <= k:
        raise InputError(f"top = {top!r}: expected an integer in 1..{k}")
    st = result.ST.reshape(k, -1) if output is None else _column(result.ST, output).reshape(k, -1)
    stc = (
        result.ST_conf.reshape(k, -1)
        if output is None
        else _column(result.ST_conf, output).reshape(k, -1)
    )
    valid = ~np.isnan(st).all(axis=0)
    if not valid.any():
        return float("nan")
    st, stc = st[:, valid], stc[:, valid]
    order = np.argsort(-st, axis=0, kind="stable")[: int(top)]
    widths = 2 * np.take_along_axis(stc, order, axis=0)
    return float(widths.max())


def needs_more_samples(result: SobolResult, target_width: float, top=3, output=None) -> bool:
    """Whether the widest interval of the top-ranked total indices exceeds a target.

    Parameters
    ----------
    result : SobolResult
    target_width : float
        Acceptable full width ``2 * ST_conf`` of the interval [-] (e.g. 0.1).
    top : int
        Number of top-ranked parameters (by ST) checked per output column.
    output : tuple of int, optional
        Restrict to one output column; default all columns.

    Returns
    -------
    bool
        True when the runner should double N.
    """
    if not np.isfinite(target_width) or target_width <= 0:
        raise InputError(f"target_width = {target_width!r}: expected a positive interval width")
    width = widest_top_interval(result, top, output)
    return bool(width > target_width)


# ----------------------------------------------------------------------------- streamed estimator
class SaltelliAccumulator:
    """S1, ST (and S2) of a Saltelli design fed chunk by chunk: memory bounded by a chunk, not N.

    Every estimator of :func:`sobol_indices_vectorized` (and SALib's second order) is a ratio of
    sums over the N base blocks, once the global mean ``m`` of all rows is known; SALib's
    normalisation ``(Y - m) / std(Y)`` enters only through ``m`` (the ``std`` cancels in every
    ratio), and ``m`` enters linearly, e.g. for the first order::

        mean((B - m)(AB_j - A)) = (sum B (AB_j - A) - m sum (AB_j - A)) / N

    So :meth:`add` keeps, per output column, the sums of ``A, B, A^2, B^2, B (AB_j - A),
    AB_j - A, (A - AB_j)^2`` and, with second order, ``A B, BA_j, AB_j, BA_j AB_l`` (j < l), and
    the same sums weighted by SALib's bootstrap resampling counts (one ``(R, n_blocks)`` matrix
    product per chunk); :meth:`result` divides them. Values are shifted by the column means of
    the first chunk before squaring, so that the sums of squares do not cancel. The numbers equal
    :func:`sobol_indices_vectorized` (and :func:`sobol_indices` for S2) to rounding (1e-12,
    tests/test_sobol_streaming.py); for given chunk boundaries they are deterministic, so a
    resumed run that feeds the same chunks in the same order gives the same bits.

    Parameters
    ----------
    problem : dict
        SALib problem (``groups`` give group indices).
    n_base : int
        Base sample N of the design.
    n_outputs : int
        Output columns C of every chunk.
    calc_second_order : bool
        The design has the BA rows; then S2 (and its bootstrap half-width) is estimated.
    conf_level, num_resamples, seed
        As in :func:`sobol_indices_vectorized` (SALib's draw of the resamples).
    bootstrap : bool
        Accumulate the bootstrap sums (False: point estimates only, ``*_conf`` NaN).
    """

    def __init__(self, problem, n_base: int, n_outputs: int, *, calc_second_order: bool = False,
                 conf_level: float = 0.95, num_resamples: int = 100, seed: int = DEFAULT_SEED,
                 bootstrap: bool = True) -> None:
        self.names = _factor_names(problem)
        _check_options(conf_level, num_resamples, seed)
        if isinstance(n_base, bool) or int(n_base) != n_base or n_base < 2:
            raise InputError(f"n_base = {n_base!r}: expected an integer >= 2")
        if isinstance(n_outputs, bool) or int(n_outputs) != n_outputs or n_outputs < 1:
            raise InputError(f"n_outputs = {n_outputs!r}: expected an integer >= 1")
        self.problem = problem
        self.k = k = len(self.names)
        self.N, self.C = int(n_base), int(n_outputs)
        self.second = bool(calc_second_order)
        self.step = 2 * k + 2 if self.second else k + 2
        self.conf_level, self.R, self.seed = float(conf_level), int(num_resamples), int(seed)
        self.bootstrap = bool(bootstrap)
        self.next_block = 0
        self._shift = None
        self._iu = np.triu_indices(k, 1)
        C = self.C
        self._s = {name: np.zeros(shape) for name, shape in self._layout()}
        self._s["n"] = 0
        self._s["y"], self._s["yy"] = np.zeros(C), np.zeros(C)
        self._s["lo"], self._s["hi"] = np.full(C, np.inf), np.full(C, -np.inf)  # A and B rows
        self._s["lo_d"], self._s["hi_d"] = np.full(C, np.inf), np.full(C, -np.inf)  # drawn A, B rows
        if self.bootstrap:
            counts, drawn = _resample_counts(self.N, self.R, self.seed)
            self._W = np.ascontiguousarray(counts)  # (N, R)
            self._drawn = np.zeros(self.N, dtype=bool)
            self._drawn[drawn] = True
            self._M = np.zeros((self.R, self._n_terms() * C))

    # layout of the per-block terms: (name, rows of the (T, C) block)
    def _layout(self):
        k, C = self.k, self.C
        out = [("A", (C,)), ("B", (C,)), ("AA", (C,)), ("BB", (C,)), ("Bd", (k, C)), ("d", (k, C)),
               ("dd", (k, C))]
        if self.second:
            out += [("AB", (C,)), ("BA", (k, C)), ("ABj", (k, C)), ("P", (len(self._iu[0]), C))]
        return out

    def _n_terms(self) -> int:
        return sum(int(np.prod(shape)) // self.C for _, shape in self._layout())

    def add(self, Y) -> None:
        """Feed the outputs ``(n_blocks * step, C)`` of the next whole base blocks (in design order)."""
        Y = np.asarray(Y, dtype=float)
        if Y.ndim == 1 and self.C == 1:
            Y = Y[:, None]
        if Y.ndim != 2 or Y.shape[1] != self.C or Y.shape[0] % self.step:
            raise ShapeError(f"Y: shape {Y.shape}; expected (a multiple of {self.step} rows = whole Saltelli "
                             f"blocks, {self.C} output columns)")
        nb = Y.shape[0] // self.step
        b0 = self.next_block
        if b0 + nb > self.N:
            raise ShapeError(f"Y: blocks {b0}..{b0 + nb} go past the design's N = {self.N} base blocks")
        if not np.all(np.isfinite(Y)):
            bad = b0 * self.step + np.flatnonzero(~np.isfinite(Y).all(axis=1))
            raise InputError(f"Y: rows {bad[:10].tolist()} contain NaN or inf; expected finite model outputs "
                             "(a failed sample cannot enter the Sobol' sums)")
        if nb == 0:
            return
        if self._shift is None:
            self._shift = Y.mean(axis=0)
        s, k = self._s, self.k
        Ys = (Y - self._shift).reshape(nb, self.step, self.C)
        A, B, AB = Ys[:, 0], Ys[:, -1], Ys[:, 1:k + 1].transpose(1, 0, 2)  # AB (k, nb, C)
        s["n"] += Y.shape[0]
        s["y"] += Ys.sum(axis=(0, 1))
        s["yy"] += (Ys ** 2).sum(axis=(0, 1))
        ab_raw = np.concatenate([Y.reshape(nb, self.step, self.C)[:, 0], Y.reshape(nb, self.step, self.C)[:, -1]])
        s["lo"] = np.minimum(s["lo"], ab_raw.min(axis=0))
        s["hi"] = np.maximum(s["hi"], ab_raw.max(axis=0))
        d = AB - A  # (k, nb, C)
        terms = {"A": A, "B": B, "AA": A * A, "BB": B * B, "Bd": (B * d).transpose(1, 0, 2),
                 "d": d.transpose(1, 0, 2), "dd": (d * d).transpose(1, 0, 2)}
        if self.second:
            BA = Ys[:, k + 1:2 * k + 1]  # (nb, k, C)
            ABt = AB.transpose(1, 0, 2)
            j, m = self._iu
            terms.update({"AB": A * B, "BA": BA, "ABj": ABt, "P": BA[:, j] * ABt[:, m]})
        for name, _ in self._layout():
            s[name] += terms[name].sum(axis=0)
        if self.bootstrap:
            drawn = self._drawn[b0:b0 + nb]
            if drawn.any():
                both = np.concatenate([Y.reshape(nb, self.step, self.C)[drawn, 0],
                                       Y.reshape(nb, self.step, self.C)[drawn, -1]])
                s["lo_d"] = np.minimum(s["lo_d"], both.min(axis=0))
                s["hi_d"] = np.maximum(s["hi_d"], both.max(axis=0))
            block = np.concatenate([terms[name].reshape(nb, -1) for name, _ in self._layout()], axis=1)
            self._M += self._W[b0:b0 + nb].T @ block
        self.next_block = b0 + nb

    @property
    def complete(self) -> bool:
        return self.next_block == self.N

    def _split(self, flat):
        """(…, T*C) bootstrap sums -> dict of (…, *shape) by term name."""
        out, i = {}, 0
        for name, shape in self._layout():
            size = int(np.prod(shape))
            out[name] = flat[..., i:i + size].reshape(flat.shape[:-1] + shape)
            i += size
        return out

    def _estimates(self, s, m):
        """S1, ST (k, ...) [and S2 (n_pairs, ...)] from sums ``s`` and the shifted global mean ``m``."""
        N = self.N
        mean_ab = (s["A"] + s["B"]) / (2 * N)
        var = (s["AA"] + s["BB"]) / (2 * N) - mean_ab ** 2
        with np.errstate(invalid="ignore", divide="ignore"):
            v = var[..., None, :]
            s1 = (s["Bd"] - m * s["d"]) / N / v
            st = 0.5 * s["dd"] / N / v
            s2 = None
            if self.second:
                j, l_ = self._iu
                vjk = (s["P"] - s["AB"][..., None, :]
                       - m * (s["BA"][..., j, :] + s["ABj"][..., l_, :] - (s["A"] + s["B"])[..., None, :])) / N / v
                s2 = vjk - s1[..., j, :] - s1[..., l_, :]
        return s1, st, s2, var

    def result(self) -> SobolResult:
        """The indices once every base block has been fed (arrays of shape ``(k, C)``)."""
        if not self.complete:
            raise InputError(f"Sobol' accumulator: {self.next_block} of {self.N} base blocks fed; expected all "
                             "(the run is not finished)")
        s, k, C = self._s, self.k, self.C
        n = s["n"]
        m = s["y"] / n  # global mean of the shifted outputs
        std = np.sqrt(np.maximum(s["yy"] / n - m ** 2, 0.0))
        with np.errstate(invalid="ignore", divide="ignore"):
            ok = (std > 0) & ((s["hi"] - s["lo"]) / std > _EPS)
        s1, st, s2, var = self._estimates(s, m)
        with np.errstate(invalid="ignore", divide="ignore"):
            good = var / std ** 2 > _EPS  # SALib: the normalised variance
        s1, st = np.where(good, s1, 0.0), np.where(good, st, 0.0)
        if s2 is not None:
            s2 = np.where(good, s2, 0.0)
        nan = np.full((k, C), np.nan)
        s1c, stc, s2c = nan, nan.copy(), None
        z = norm.ppf(0.5 + self.conf_level / 2)
        if self.bootstrap:
            b = self._split(self._M)
            s1_b, st_b, s2_b, var_b = self._estimates(b, m)
            good_b = (var_b / std ** 2 > _EPS)[:, None, :]
            s1_b, st_b = np.where(good_b, s1_b, 0.0), np.where(good_b, st_b, 0.0)
            varied = s["hi_d"] != s["lo_d"]
            s1c = np.where(varied, z * s1_b.std(axis=0, ddof=1), 0.0)
            stc = np.where(varied, z * st_b.std(axis=0, ddof=1), 0.0)
            if s2_b is not None:
                s2c = z * np.where(good_b, s2_b, 0.0).std(axis=0, ddof=1)
        S2 = S2c = None
        if s2 is not None:
            j, l_ = self._iu
            S2 = np.full((k, k, C), np.nan)
            S2[j, l_] = np.where(ok, s2, np.nan)
            S2c = np.full((k, k, C), np.nan)
            if s2c is not None:
                S2c[j, l_] = np.where(ok, s2c, np.nan)
        _warn_constant(int(np.count_nonzero(~ok)), C)
        interval = (f"{100 * self.conf_level:g}% bootstrap half-widths (R={self.R}, seed={self.seed})"
                    if self.bootstrap else "no intervals")
        label = _label(self.problem, self.N, k, interval) + (", S2 (Saltelli 2002)" if self.second else "")
        return SobolResult(tuple(self.names), np.where(ok, s1, np.nan), np.where(ok, s1c, np.nan),
                           np.where(ok, st, np.nan), np.where(ok, stc, np.nan), self.N, self.conf_level,
                           self.R if self.bootstrap else 0, self.seed if self.bootstrap else 0,
                           bool(self.problem.get("groups")), label, S2=S2, S2_conf=S2c)


def sobol_indices_streamed_replicated(accumulators, conf_level=0.95) -> SobolResult:
    """Randomized-QMC replicate intervals from R >= 3 complete accumulators of independently
    scrambled designs (replicate 0 first): the point estimates of replicate 0 and half-widths
    ``t_{R-2}((1 + conf_level)/2) * s``, as :func:`sobol_indices_replicated` (S2 included)."""
    accs = list(accumulators)
    R = len(accs)
    if R < 3:
        raise InputError(f"accumulators: {R}; expected at least 3 independently scrambled designs")
    if not 0 < conf_level < 1:
        raise InputError(f"conf_level = {conf_level!r}: expected a fraction between 0 and 1")
    res = [a.result() for a in accs]
    tq = float(student_t.ppf(0.5 + conf_level / 2, R - 2))
    ok = np.logical_and.reduce([np.isfinite(r.ST) for r in res])

    def spread(key):
        arr = [getattr(r, key) for r in res[1:]]
        if arr[0] is None:
            return None
        return tq * np.stack(arr).std(axis=0, ddof=1)

    r0 = res[0]
    s2c = spread("S2")
    label = _label(accs[0].problem, r0.n_base, len(r0.names), f"{100 * conf_level:g}% randomized-QMC "
                   f"half-widths (t with {R - 2} dof over R={R} independently scrambled designs)")
    return SobolResult(r0.names, r0.S1, np.where(ok, spread("S1"), np.nan), r0.ST, np.where(ok, spread("ST"), np.nan),
                       r0.n_base, float(conf_level), 0, 0, r0.grouped, label, "replicates", R, S2=r0.S2, S2_conf=s2c)
