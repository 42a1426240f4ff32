"""Summaries of a finished study run: pure functions from runs to tables.

Pure statistics come from :mod:`impmob_uq.stats`; this module arranges them per channel as
DataFrames keyed by the results file they become (``docs/results_folder.md``); writing them is
:mod:`impmob_uq.io.results`' job. Every statistic says what it is (order-statistic percentile over
the Monte Carlo samples, normal tolerance limit P beta/gamma on log data, ...).
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd

from ..stats.percentiles import SmallSampleWarning, percentiles
from ..stats.sobol import (
    ConstantOutputWarning,
    ranking_table,
    sobol_convergence,
    sobol_indices_replicated,
    sobol_indices_vectorized,
)
from ..stats.tolerance import (
    assumed_spread_limit,
    distribution_free_limit,
    normal_prediction_limit,
    normal_tolerance_limit,
)
from .levels_stage import level_channels


def _level_name(p: float) -> str:
    return f"P{p:g}"


def design_tables(study, designs, runs) -> tuple[dict, dict]:
    """The sample designs and per-sample rms of every design, and the failure list.

    Returns ``(tables, designs_frames)``: ``tables`` holds ``samples_rms_<design>`` and
    ``failures`` (when any); ``designs_frames`` holds ``design_<design>``.
    """
    tables, frames, failures = {}, {}, []
    for key, design in designs.items():
        r = runs[key]
        s = pd.DataFrame(r.rms, columns=r.channels.table["channel"])
        s.insert(0, "sample", np.arange(len(s)))
        tables[f"samples_rms_{key}"] = s
        frames[f"design_{key}"] = design.to_frame()
        for i, msg in r.failures:
            row = {"design": key, "sample": i, "message": msg}
            row.update({n: design.values[i, j] for j, n in enumerate(design.names)})
            failures.append(row)
    if failures:
        tables["failures"] = pd.DataFrame(failures)
    return tables, frames


def nominal_rms(study, nominal) -> np.ndarray:
    """The nominal response's rms per channel by the study's rule (``[frequency] quadrature``):
    ``nominal.grms()`` (the trapezoid rule), or the peak-corrected trapezoid rule."""
    q = getattr(getattr(study, "frequency", None), "quadrature", "trapezoid")
    if q == "trapezoid":
        return nominal.grms()
    from ..physics.spectral import rms

    return rms(nominal.f_hz, nominal.psd, axis=-2, quadrature=q)


def nominal_tables(study, nominal) -> dict:
    """``channels``, ``parameters``, ``nominal_psd`` and ``nominal_rms``."""
    channels = nominal.channels.table
    nom = pd.DataFrame(nominal.psd, columns=channels["channel"])
    nom.insert(0, "f_hz", study.f_hz)
    nrms = channels[["channel", "unit", "quantity", "rms_unit"]].copy()
    nrms.insert(3, "rms", nominal_rms(study, nominal))
    tables = {"channels": channels, "parameters": _parameters_table(study), "nominal_psd": nom, "nominal_rms": nrms}
    if nominal.path_psd is not None:
        tables["path_contributions"] = path_contributions_table(nominal)
    return tables


def path_contributions_table(nominal) -> pd.DataFrame:
    """Each load path's share of every channel's nominal rms (``path_contributions``).

    The paths (acoustic, mechanical = base and point forces) are uncorrelated, so their mean
    squares add up to the combined one: ``share_<path>`` is the path's fraction of it [-].
    """
    t = nominal.channels.table[["channel", "unit", "quantity", "rms_unit"]].copy()
    combined = nominal.grms()
    for path, rms in nominal.path_grms().items():
        t[f"rms_{path}"] = rms
    t["rms_combined"] = combined
    for path, rms in nominal.path_grms().items():
        with np.errstate(invalid="ignore", divide="ignore"):
            t[f"share_{path}"] = np.where(combined > 0, rms**2 / combined**2, np.nan)
    return t


def heritage_table(study) -> pd.DataFrame | None:
    """One row per heritage-fitted parameter (``heritage_fits``), or None."""
    if not study.heritage:
        return None
    rows = []
    for name, fit in study.heritage.items():
        rows.append({"parameter": name, "column": fit.column, "family": fit.family, "n": fit.n,
                     **{f"param_{k}": v for k, v in fit.parameters.items()},
                     "log_likelihood": fit.log_likelihood, "aic": fit.aic,
                     "anderson_darling": fit.ad_statistic, "ad_pvalue": fit.ad_pvalue,
                     "ks_statistic": fit.ks_statistic, "ks_pvalue_approx": fit.ks_pvalue,
                     "spread_used": fit.spread, "confidence": fit.confidence, "sigma_ml": fit.sigma_ml,
                     "sigma_used": fit.sigma_used, "distribution": fit.distribution.describe(),
                     "notes": " ".join(fit.notes)})
    return pd.DataFrame(rows)


def provenance_table(study) -> pd.DataFrame:
    """``provenance``: one row per input and where it comes from (input, value_or_file, provenance, kind)."""
    from .config_provenance import provenance_frame

    return provenance_frame(study.provenance)


def _parameters_table(study) -> pd.DataFrame:
    rows = []
    groups = study.space.group_of or (None,) * study.space.dimension
    for p, g in zip(study.space.parameters, groups):
        lo, hi = p.distribution.support
        rows.append({"name": p.name, "target": p.target, "mode": p.mode, "distribution": p.distribution.describe(),
                     "nominal": p.nominal, "lower": lo, "upper": hi, "group": g, "note": getattr(p, "note", "")})
    return pd.DataFrame(rows)


# ----------------------------------------------------------------------------- Monte Carlo
def _ok_rows(r):
    return ~r.failed


def monte_carlo_tables(study, r, nominal) -> tuple[dict, dict]:
    """Percentile PSD envelopes, rms statistics, statistical limits and histograms of a Monte Carlo run.

    Returns ``(tables, extras)``; ``extras`` holds ``notes`` (list of str) and the percentile object.
    """
    tables = {}
    levels = study.outputs.percentile_fractions
    ok = _ok_rows(r)
    names = list(r.channels.table["channel"])
    psd_names = [names[i] for i in r.psd_channels]
    n = int(ok.sum())
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", SmallSampleWarning)
        pct = _percentiles_by_block(r.psd, ok, levels)  # (n_levels, F, C)
    f = r.f_hz
    cols = {"f_hz": np.repeat(f, len(psd_names)), "channel": np.tile(psd_names, len(f))}
    for lv, val in zip(study.outputs.percentiles, pct.values):
        cols[_level_name(lv)] = val.reshape(-1)
    tables["psd_percentiles"] = pd.DataFrame(cols)
    conf = pd.DataFrame({"level": [_level_name(p) for p in study.outputs.percentiles], "beta": pct.levels,
                         "n": pct.n_samples, "rank": pct.ranks, "confidence": pct.confidence,
                         "label": list(pct.labels)})
    tables["percentile_confidence"] = conf
    # rms statistics per channel
    rms = r.rms[ok]
    t = r.channels.table[["channel", "unit", "quantity", "rms_unit"]].copy()
    t["nominal"] = nominal_rms(study, nominal)
    t["mean"] = rms.mean(axis=0)
    t["std"] = rms.std(axis=0, ddof=1) if n > 1 else np.nan
    t["cov"] = t["std"] / t["mean"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmallSampleWarning)
        rp = percentiles(rms, levels)
    for lv, val in zip(study.outputs.percentiles, rp.values):
        t[_level_name(lv)] = val
    t["mean_plus_3sigma"] = t["mean"] + 3 * t["std"]
    limits = []
    for req in study.outputs.tolerance:
        lim = _limit(rms, req)
        if lim is None:
            continue
        t[f"limit:{req.label}"] = lim.limit
        for c, v in zip(t["channel"], np.atleast_1d(lim.limit)):
            limits.append({"channel": c, "kind": lim.kind, "beta": lim.beta, "gamma": lim.gamma, "n": lim.n_samples,
                           "factor": lim.factor, "confidence": lim.confidence, "label": lim.label, "value": v})
    tables["rms_statistics"] = t
    if limits:
        tables["statistical_limits"] = pd.DataFrame(limits)
    hist = []
    for j, c in enumerate(t["channel"]):
        counts, edges = np.histogram(rms[:, j], bins=min(30, max(5, n // 10)))
        hist.append(pd.DataFrame({"channel": c, "bin_lower": edges[:-1], "bin_upper": edges[1:], "count": counts}))
    tables["rms_histograms"] = pd.concat(hist, ignore_index=True)
    notes = sorted({str(w.message) for w in caught})
    # a percentile level the sample size cannot resolve (its order statistic is the maximum)
    for lv, c, rk in zip(study.outputs.percentiles, pct.confidence, pct.ranks):
        if rk >= pct.n_samples:
            notes.append(f"{_level_name(lv)} from n = {pct.n_samples} samples is the sample maximum X_({rk}); "
                         f"the confidence that it bounds the true P{lv:g} is only {100 * c:.0f} %")
    for req in study.outputs.tolerance:
        if req.kind in ("distribution_free",):
            from ..stats.percentiles import min_samples

            need = min_samples(req.beta, req.gamma)
            if n < need:
                notes.append(f"{req.label}: needs n >= {need} samples, the study has {n}; the largest sample "
                             "is reported with the confidence it reaches")
    return tables, {"notes": notes, "psd_percentiles": pct}


def _percentiles_by_block(psd, ok, levels, block_bytes: float = 128e6):
    """:func:`~impmob_uq.stats.percentiles.percentiles` of the rows ``ok`` of ``psd`` (n, F, C),
    a block of frequencies at a time: the same numbers (each column is sorted on its own) with
    working copies of one block instead of the whole array."""
    n, n_f, n_c = int(ok.sum()), psd.shape[1], psd.shape[2]
    step = max(1, int(block_bytes // max(1, n * n_c * 8 * 3)))  # float64 copy, sorted copy, quantile copy
    parts = [percentiles(psd[ok, i:i + step], levels) for i in range(0, n_f, step)]
    return replace(parts[0], values=np.concatenate([p.values for p in parts], axis=1),
                   interpolated=np.concatenate([p.interpolated for p in parts], axis=1))


def _limit(rms, req):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SmallSampleWarning)
        if req.kind == "normal":
            return normal_tolerance_limit(rms, req.beta, req.gamma, quantity="rms")
        if req.kind == "assumed_spread":
            return assumed_spread_limit(rms, sigma_db=req.sigma_db, beta=req.beta, gamma=req.gamma, power=False)
        if req.kind == "distribution_free":
            return distribution_free_limit(rms, req.beta, req.gamma)
        if req.kind == "prediction":
            return normal_prediction_limit(rms, req.gamma, quantity="rms")
    return None


# ----------------------------------------------------------------------------- Sobol
def sobol_interval_note(res, n_replicates: int, n_failed: int) -> str:
    """How the Sobol' intervals of ``res`` were obtained (replicate or bootstrap), for the notes."""
    note = "Sobol' intervals: " + res.label.split(", ", 3)[-1] + "."
    if n_replicates and n_failed:
        note += (f" The {n_replicates} replicate designs had {n_failed} failed model runs, so the "
                 "intervals are SALib's bootstrap (too wide for a QMC design).")
    return note


def sobol_rms_table(res, names) -> pd.DataFrame:
    """``sobol_rms``: the ranking of every parameter for each rms channel ``names[j]`` (column j)."""
    rows = []
    for j, c in enumerate(names):
        df = ranking_table(res, (j,))
        df.insert(0, "channel", c)
        rows.append(df)
    return pd.concat(rows, ignore_index=True)


def sobol_bands_table(rb, band_channel_names, band_centers) -> pd.DataFrame:
    """``sobol_bands``: S1/ST per band channel, band centre [Hz] and parameter, from the indices
    ``rb`` of the band mean squares (columns: bands within channels)."""
    k, nb, nc = len(rb.names), len(band_centers), len(band_channel_names)
    return pd.DataFrame({
        "channel": np.tile(band_channel_names, nb * k),
        "band_center_hz": np.tile(np.repeat(band_centers, nc), k),
        "parameter": np.repeat(rb.names, nb * nc),
        "S1": rb.S1.reshape(-1), "S1_conf": rb.S1_conf.reshape(-1),
        "ST": rb.ST.reshape(-1), "ST_conf": rb.ST_conf.reshape(-1),
    })


def sobol_convergence_table(conv, channel_names) -> pd.DataFrame:
    """``sobol_convergence``: the convergence history of each channel ``channel_names[jj]``."""
    parts = []
    for jj, name in enumerate(channel_names):
        df = conv.table((jj,))
        df.insert(0, "channel", name)
        parts.append(df.rename(columns={"N": "n_base"}))
    return pd.concat(parts, ignore_index=True)


def sobol_tables(study, design, r, band_centers, replicates=()) -> tuple[dict, str]:
    """First/total Sobol' indices of every rms channel (and of band mean squares, second order and
    convergence when available), and a note saying how the intervals were obtained.

    ``r`` is the run of the study's design (replicate 0: the point estimates); ``replicates`` the
    runs of the other independently scrambled designs of the same size. With two or more of them
    and no failed run, every half-width ``*_conf`` is the randomized-QMC replicate interval
    (:func:`~impmob_uq.stats.sobol.sobol_indices_replicated`), else SALib's bootstrap. The point
    estimates are the same either way. Second-order indices keep SALib's bootstrap.
    """
    tables = {}
    problem = study.space.to_salib_problem()
    if r.failures:
        note = pd.DataFrame({"note": [f"Sobol' indices not computed: {len(r.failures)} failed model runs "
                                      "(see failures.csv)"]})
        return {"sobol_rms": note}, f"Sobol' indices not computed: {len(r.failures)} failed model runs."
    names = list(r.channels.table["channel"])
    second = bool(design.calc_second_order)
    replicates = list(replicates)
    failed = sum(len(x.failures) for x in replicates)
    use_reps = len(replicates) >= 2 and not failed

    def indices(first, others):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConstantOutputWarning)
            if use_reps:
                return sobol_indices_replicated([first] + others, problem, calc_second_order=second)
            return sobol_indices_vectorized(first, problem, calc_second_order=second)

    res = indices(r.rms, [x.rms for x in replicates])
    note = sobol_interval_note(res, len(replicates), failed)
    tables["sobol_rms"] = sobol_rms_table(res, names)
    if r.band_ms is not None:
        rb = indices(r.band_ms.astype(float), [x.band_ms.astype(float) for x in replicates])
        tables["sobol_bands"] = sobol_bands_table(rb, [names[i] for i in r.band_channels], band_centers)
    acc = [j for j, q in enumerate(r.channels.table["quantity"]) if q == "accel"]
    if second:  # second-order indices on request: SALib's estimator, per unit acceleration rms
        from ..stats.sobol import sobol_indices

        parts = []
        for j in acc:
            df = sobol_indices(r.rms[:, j], problem, calc_second_order=True)
            s2 = [c for c in df.columns if c.startswith("S2_") and not c.startswith("S2_conf_")]
            long = df.melt(id_vars=["parameter"], value_vars=s2, var_name="with", value_name="S2").dropna()
            conf = df.melt(id_vars=["parameter"], value_vars=["S2_conf_" + c[3:] for c in s2],
                           var_name="with", value_name="S2_conf").dropna()
            long["with"] = long["with"].str[3:]
            conf["with"] = conf["with"].str[8:]
            m = long.merge(conf, on=["parameter", "with"])
            m.insert(0, "channel", names[j])
            parts.append(m)
        if parts:
            tables["sobol_second_order"] = pd.concat(parts, ignore_index=True)
    if design.n_base >= 32:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConstantOutputWarning)
            conv = sobol_convergence(r.rms[:, acc], problem, calc_second_order=second,
                                     replicates=[x.rms[:, acc] for x in replicates] if use_reps else None)
        tables["sobol_convergence"] = sobol_convergence_table(conv, [names[j] for j in acc])
    return tables, note


# ----------------------------------------------------------------------------- Morris
def morris_table(study, design, r) -> pd.DataFrame | None:
    """Morris elementary-effect screening of every acceleration and force rms channel."""
    from ..stats.morris import morris_screening

    if r.failures:
        return None
    problem = study.space.to_salib_problem()
    names = list(r.channels.table["channel"])
    sel = [j for j, q in enumerate(r.channels.table["quantity"]) if q in ("accel", "force")]
    df = morris_screening(design.unit, r.rms[:, sel], problem, num_levels=design.options.get("num_levels", 4))
    df["output"] = [names[sel[int(o)]] if str(o).isdigit() else o for o in df["output"]]
    return df


# ----------------------------------------------------------------------------- summary
def summary_table(study, tables, nominal) -> pd.DataFrame:
    """The closing table, one row per unit: nominal, mean and P95 grms, levels, top parameter."""
    channels = nominal.channels
    rms = nominal_rms(study, nominal)
    rows = []
    stats = tables.get("rms_statistics")
    sob = tables.get("sobol_rms")
    mor = tables.get("morris")
    levels = tables.get("levels_summary")
    direction = next((src.location for src in study.system.excitation.sources if src.kind == "base"), None)
    for u in study.system.units:
        j = channels.index(**level_channels(u, direction)[1])  # the channel the unit's levels come from
        c = channels.names[j]
        row = {"unit": u.name, "channel": c, "nominal_grms": float(rms[j])}
        if stats is not None:
            s = stats.set_index("channel").loc[c]
            row["mean_grms"] = s["mean"]
            if "P95" in s:
                row["P95_grms"] = s["P95"]
        if levels is not None and u.name in set(levels["unit"]):
            lv = levels.set_index("unit").loc[u.name]
            for k in lv.index:
                if k != "channel":
                    row[k] = lv[k]
        if sob is not None and "ST" in sob and len(sob):
            top = sob[sob["channel"] == c].sort_values("ST", ascending=False).head(1)
            if len(top):
                row["top_parameter"] = top["parameter"].iloc[0]
                row["top_ST"] = top["ST"].iloc[0]
        elif mor is not None and len(mor):
            top = mor[mor["output"] == c].sort_values("mu_star", ascending=False).head(1)
            if len(top):
                row["top_parameter"] = top["parameter"].iloc[0]
        rows.append(row)
    return pd.DataFrame(rows)
