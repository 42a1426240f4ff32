"""Figures of the levels files: the statistic under the specs, the envelope trade, the load factors.

A leaf like :mod:`impmob_uq.study.plots` (matplotlib object API on the Agg canvas, the same figure
size and PNG settings); every ``plot_*`` takes a results folder (a path, a :class:`ResultsFolder`
or a dict of DataFrames keyed like the file names without ``.csv``), what to plot and
``out_path``, and returns the PNG path, or ``None`` when the file it needs is absent.

* :func:`plot_statistic_and_specs` -- ``levels/statistic_<unit>.csv`` at full resolution under
  the acceptance, qualification and notched qualification specs, each labelled with its grms
  and its excess over the statistic (``levels/excess.csv``);
* :func:`plot_trade` -- ``levels/trade_<unit>.csv``: excess [dB grms] against the breakpoint
  count, one line per slope limit, the study's choice and the best entry marked;
* :func:`plot_load_factors` -- ``levels/load_factors.csv``: per unit the 3-sigma quasi-static
  and Miles load factors (the study statistic, with the P50-P95 range), the blanket practice and
  the mass-acceleration curve.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from impmob_uq.io.results import as_results
from impmob_uq.physics.spectral import rms
from impmob_uq.study.plots import _figure, _fmt, _loglog, _positive, _save, _title

__all__ = ["plot_statistic_and_specs", "plot_trade", "plot_load_factors", "FREQUENCY_TICKS_HZ"]

#: frequency ticks of the log axes [Hz]
FREQUENCY_TICKS_HZ = (20, 50, 100, 200, 500, 1000, 2000)


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _ticks(ax, f_lo, f_hi):
    from matplotlib.ticker import FixedLocator, NullFormatter

    ticks = [t for t in FREQUENCY_TICKS_HZ if f_lo * 0.999 <= t <= f_hi * 1.001]
    if len(ticks) >= 2:
        ax.xaxis.set_major_locator(FixedLocator(ticks))
        ax.set_xticklabels([f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_formatter(NullFormatter())


def _legend_outside(ax):
    handles, _ = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7.5, frameon=False)


def _excess_label(excess, unit, spec):
    if excess is None:
        return ""
    row = excess[(excess["unit"].astype(str) == unit) & (excess["spec"].astype(str) == spec)]
    if not len(row):
        return ""
    r = row.iloc[0]
    return f", {r['excess_rms_db']:+.1f} dB grms over the statistic"


def plot_statistic_and_specs(results, unit: str, out_path) -> Path | None:
    """The statistic a unit's specs are built from, at every grid frequency, under its specs.

    Reads ``levels/statistic_<unit>.csv`` (required), ``levels/<unit>_qualification_notched.csv``
    and ``levels/excess.csv`` (optional).
    """
    res = as_results(results)
    stat = res.frame(f"levels/statistic_{_safe(unit)}")
    if stat is None or "statistic_g2_hz" not in stat:
        return None
    excess = res.frame("levels/excess")
    f = stat["frequency_hz"].to_numpy(float)
    fig = _figure()
    ax = fig.add_subplot()
    s = stat["statistic_g2_hz"].to_numpy(float)
    ax.plot(f, _positive(s), color="tab:blue", linewidth=1.2, label="statistic (per frequency)")
    if "enveloped_g2_hz" in stat and not np.allclose(stat["enveloped_g2_hz"], s):
        ax.plot(f, _positive(stat["enveloped_g2_hz"]), color="tab:blue", linewidth=0.8, linestyle=":",
                label="statistic, max-hold smoothed (enveloped)")
    drawn = [s]
    for column, spec, style in (("acceptance_g2_hz", "acceptance", dict(color="tab:green", linestyle="--")),
                                ("qualification_g2_hz", "qualification", dict(color="tab:red", linestyle="-"))):
        if column in stat:
            v = stat[column].to_numpy(float)
            grms = float(rms(f, v))
            ax.plot(f, _positive(v), linewidth=1.6, **style,
                    label=f"{spec} ({_fmt(grms)} grms{_excess_label(excess, unit, spec)})")
            drawn.append(v)
    notched = res.frame(f"levels/{unit}_qualification_notched")
    if notched is not None and {"frequency_hz", "asd"} <= set(notched.columns):
        row = excess[(excess["unit"].astype(str) == unit) & (excess["spec"] == "qualification notched")] \
            if excess is not None else None
        grms = f", {_fmt(row['spec_rms'].iloc[0])} grms" if row is not None and len(row) else ""
        ax.plot(notched["frequency_hz"], _positive(notched["asd"]), color="tab:orange", linewidth=1.2,
                label=f"qualification, force-limit notched{grms}")
    _loglog(ax, f)
    _ticks(ax, float(f.min()), float(f.max()))
    v = np.concatenate([np.ravel(_positive(a)) for a in drawn])
    v = v[np.isfinite(v)]
    if v.size:
        ax.set_ylim(max(v.min(), v.max() * 1e-8) / 2, v.max() * 3)
    ax.set_ylabel("PSD [g$^2$/Hz]")
    _title(ax, f"{unit}: the statistic under the specs built from it")
    _legend_outside(ax)
    return _save(fig, out_path)


def plot_trade(results, unit: str, out_path) -> Path | None:
    """Excess of the envelope over the statistic vs breakpoint count, one line per slope limit.

    Reads ``levels/trade_<unit>.csv`` (only written with ``[levels] trade_table = true``).
    """
    res = as_results(results)
    tr = res.frame(f"levels/trade_{_safe(unit)}")
    if tr is None or not len(tr) or "excess_rms_db" not in tr:
        return None
    fig = _figure()
    ax = fig.add_subplot()
    for slope in sorted(set(tr["slope_limit_db_oct"].astype(float))):
        rows = tr[tr["slope_limit_db_oct"].astype(float) == slope].sort_values("max_breakpoints")
        ax.plot(rows["max_breakpoints"], rows["excess_rms_db"], marker="o", markersize=3.5, linewidth=1.3,
                label=f"slopes within +-{slope:g} dB/oct")
    for flag, style, word in (("chosen", dict(marker="*", s=160, color="black"), "the study's choice"),
                              ("best", dict(marker="o", s=110, facecolors="none", edgecolors="tab:red"), "least excess")):
        if flag in tr:
            hit = tr[tr[flag].astype(str).str.lower() == "true"]
            if len(hit):
                r = hit.iloc[0]
                ax.scatter([r["max_breakpoints"]], [r["excess_rms_db"]], zorder=5, **style,
                           label=f"{word}: {int(r['max_breakpoints'])} breakpoints, +-{r['slope_limit_db_oct']:g} "
                                 f"dB/oct, {r['excess_rms_db']:+.2f} dB")
    ax.set_xscale("log")
    counts = sorted(set(int(n) for n in tr["max_breakpoints"]))
    from matplotlib.ticker import FixedLocator, NullFormatter

    ax.xaxis.set_major_locator(FixedLocator(counts))
    ax.set_xticklabels([str(n) for n in counts])
    ax.xaxis.set_minor_formatter(NullFormatter())
    ax.set_xlabel("Breakpoints allowed [-]")
    ax.set_ylabel("Excess over the statistic [dB grms]")
    ax.set_ylim(bottom=0)
    ax.grid(True, alpha=0.4)
    _title(ax, f"{unit}: excess of the acceptance envelope over the statistic")
    _legend_outside(ax)
    return _save(fig, out_path)


def plot_load_factors(results, out_path) -> Path | None:
    """Design load factors per unit (first interface axis): statistic bars with the P50-P95 range,
    blanket practice and mass-acceleration curve as markers. Reads ``levels/load_factors.csv``."""
    res = as_results(results)
    lf = res.frame("levels/load_factors")
    if lf is None or not len(lf) or "quantity" not in lf:
        return None
    first = lf.groupby("unit", sort=False)["dof"].transform("first")
    lf = lf[lf["dof"] == first]
    units = list(dict.fromkeys(lf["unit"].astype(str)))
    quantities = [("quasi_static_g", "3-sigma quasi-static (F / M0)", "tab:blue"),
                  ("miles_g", "3-sigma Miles on the coupled interface PSD", "tab:cyan")]
    fig = _figure()
    ax = fig.add_subplot()
    x = np.arange(len(units))
    width = 0.35
    for k, (q, label, color) in enumerate(quantities):
        rows = lf[lf["quantity"] == q].set_index("unit").reindex(units)
        value = rows["statistic_value"].to_numpy(float) if "statistic_value" in rows else rows["nominal"].to_numpy(float)
        stat = str(rows["statistic"].dropna().iloc[0]) if "statistic" in rows and rows["statistic"].notna().any() else ""
        ax.bar(x + (k - 0.5) * width, value, width, color=color, label=f"{label}, {stat}".rstrip(", "))
        if {"p50", "p95"} <= set(rows.columns):
            ax.vlines(x + (k - 0.5) * width, rows["p50"], rows["p95"], color="black", linewidth=1.2)
    qs = lf[lf["quantity"] == "quasi_static_g"].set_index("unit").reindex(units)
    if "blanket_miles" in qs and qs["blanket_miles"].notna().any():
        ax.scatter(x, qs["blanket_miles"], marker="v", color="tab:purple", zorder=5, s=50,
                   label="blanket practice (Miles on the blanket spec)")
    if "mass_acceleration_curve" in qs and qs["mass_acceleration_curve"].notna().any():
        ax.scatter(x, qs["mass_acceleration_curve"], marker="D", color="tab:brown", zorder=5, s=40,
                   label="mass-acceleration curve at M0")
    ax.set_xticks(x)
    ax.set_xticklabels(units, rotation=30 if len(units) > 4 else 0, ha="right" if len(units) > 4 else "center")
    ax.set_yscale("log")
    ax.set_ylabel("Load factor [g]")
    ax.grid(True, axis="y", which="both", alpha=0.3)
    _title(ax, "Design load factors (black lines: P50-P95 over the samples)")
    _legend_outside(ax)
    return _save(fig, out_path)
