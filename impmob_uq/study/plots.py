"""Figures of a results folder (``docs/results_folder.md``), drawn from the files on disk.

A leaf of the study layer: it reads CSV/JSON written by the runner and draws PNGs with
matplotlib's object API on the Agg canvas (no pyplot, no global matplotlib state), so it is safe in
worker processes and tests. Every ``plot_*`` function takes a results folder (a path, a
:class:`ResultsFolder` or a dict of DataFrames keyed like the file names without ``.csv``), what
to plot and ``out_path``; it returns the PNG path, or ``None`` when the inputs it needs are absent
(optional files), so callers can skip the figure.

All figures are ``FIGURE_SIZE_IN`` at ``DPI``, i.e. ``FIGURE_PIXELS`` (width, height) pixels,
written as 8-bit palette PNGs without software metadata (small and byte-identical across runs).
Frequency axes carry the ticks ``FREQUENCY_TICKS_HZ``; legends sit outside the axes (right), so
they never cover data.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from impmob_uq.io.results import LevelSpec, ResultsFolder, as_results, channel_quantity, spec_label
from impmob_uq.levels.spec import BreakpointSpec

__all__ = [
    "FIGURE_SIZE_IN",
    "DPI",
    "FIGURE_PIXELS",
    "ResultsFolder",
    "LevelSpec",
    "as_results",
    "spec_label",
    "channel_quantity",
    "plot_psd_bands",
    "plot_levels",
    "plot_rms_histogram",
    "plot_sobol_bars",
    "plot_sobol_map",
    "plot_morris",
    "plot_sobol_convergence",
    "plot_executive",
    "plot_coupled_vs_bare",
    "FREQUENCY_TICKS_HZ",
]

#: labelled frequency ticks [Hz]
FREQUENCY_TICKS_HZ = (20, 50, 100, 200, 500, 1000, 2000, 5000, 10000)

#: figure size [in] and resolution [dot/in]; FIGURE_PIXELS = (width, height) [px]
FIGURE_SIZE_IN = (8.0, 5.0)
DPI = 100
FIGURE_PIXELS = (round(FIGURE_SIZE_IN[0] * DPI), round(FIGURE_SIZE_IN[1] * DPI))

_SPEC_STYLE = {
    "input": dict(color="0.35", linestyle=":", linewidth=1.6),
    "acceptance": dict(color="tab:green", linestyle="--", linewidth=1.6),
    "qualification": dict(color="tab:red", linestyle="-", linewidth=2.0),
    "force_limit": dict(color="tab:red", linestyle="-", linewidth=2.0),
    "qualification_notched": dict(color="tab:orange", linestyle="-", linewidth=1.3),
}
_BLANKET_COLORS = ("tab:purple", "tab:brown", "tab:pink", "tab:olive", "tab:cyan")


# --------------------------------------------------------------------------------------------
# drawing
# --------------------------------------------------------------------------------------------
def _figure():
    fig = Figure(figsize=FIGURE_SIZE_IN, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, out_path) -> Path:
    """Render and write an 8-bit palette PNG (about a third of the RGBA size; no metadata, so the
    same figure is the same file on any machine)."""
    from PIL import Image

    out = Path(out_path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    img = Image.fromarray(np.ascontiguousarray(rgba[..., :3]), mode="RGB")
    img = img.quantize(colors=128, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE)
    img.save(out, format="PNG", optimize=True)
    return out


def _title(ax, text: str) -> None:
    """The axes title at the default place, fixed (``y = 1``): matplotlib otherwise searches, on
    every layout pass and draw, for top-side tick labels to clear (these figures have none), which
    was a tenth to a fifth of a figure's time; the same pixels."""
    ax.set_title(text, y=1.0)


def _legend(ax, **kwargs):
    """Legend outside the axes on the right: it never covers data (constrained layout makes room)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0, fontsize=7.5,
                  frameon=False, **kwargs)


def _frequency_ticks(ax, f_lo: float, f_hi: float) -> None:
    from matplotlib.ticker import FixedLocator, NullFormatter

    ticks = [t for t in FREQUENCY_TICKS_HZ if f_lo * 0.999 <= t <= f_hi * 1.001]
    if len(ticks) >= 2:
        ax.xaxis.set_major_locator(FixedLocator(ticks))
        ax.set_xticklabels([f"{t:g}" for t in ticks])
        ax.xaxis.set_minor_formatter(NullFormatter())


def _unit_tex(unit: str) -> str:
    return re.sub(r"\^(\d)", r"$^\1$", unit)


def _positive(values) -> np.ndarray:
    a = np.asarray(values, dtype=float)
    return np.where(np.isfinite(a) & (a > 0), a, np.nan)


def _fmt(x: float) -> str:
    """3 significant digits without scientific notation in the usual range."""
    if x is None or not np.isfinite(x):
        return "n/a"
    if x == 0:
        return "0"
    mag = math.floor(math.log10(abs(x)))
    if mag >= 6 or mag < -3:
        return f"{x:.2e}"
    if mag >= 2:
        return f"{round(x, 2 - mag):.0f}"
    return f"{x:.{2 - mag}f}"


_R10 = np.array([1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0, 10.0])


def _band_label(center_hz: float) -> str:
    """Nominal name of a 1/3-octave band (IEC 61260 R10 preferred number), e.g. 24.8 -> ``"25"``."""
    if not np.isfinite(center_hz) or center_hz <= 0:
        return str(center_hz)
    decade = 10.0 ** math.floor(math.log10(center_hz))
    mant = _R10[np.argmin(np.abs(np.log(_R10 * decade / center_hz)))]
    value = mant * decade
    if abs(math.log(value / center_hz)) > 0.06:  # not a preferred-number band: plain 3 digits
        value = center_hz
    return f"{value:.0f}" if value >= 100 else f"{value:.3g}"


def _col(frame: pd.DataFrame, *names):
    for n in names:
        if n in frame.columns:
            return n
    return None


def _rows(frame, column, value):
    if frame is None or column is None or column not in frame.columns:
        return None
    out = frame[frame[column].astype(str) == str(value)]
    return out if len(out) else None


def _loglog(ax, f):
    ax.set_xscale("log")
    ax.set_yscale("log", nonpositive="mask")
    ax.set_xlim(float(np.min(f)), float(np.max(f)))
    _frequency_ticks(ax, float(np.min(f)), float(np.max(f)))
    ax.grid(True, which="major", alpha=0.5)
    ax.grid(True, which="minor", alpha=0.15)
    ax.set_xlabel("Frequency [Hz]")


def _draw_band(ax, pct: pd.DataFrame, *, full=True):
    f = pct["f_hz"].to_numpy(float)
    order = np.argsort(f)
    f = f[order]

    def level(name):
        return _positive(pct[name].to_numpy(float)[order]) if name in pct else None

    p50, p95, p99 = level("P50"), level("P95"), level("P99")
    if p50 is not None and p95 is not None:
        ax.fill_between(f, p50, p95, color="tab:blue", alpha=0.35, linewidth=0, label="P50-P95 band" + (" (coupled)" if not full else ""))
    if full and p95 is not None and p99 is not None:
        ax.fill_between(f, p95, p99, color="tab:blue", alpha=0.15, linewidth=0, label="P95-P99 band")
    if p95 is not None:
        ax.plot(f, p95, color="tab:blue", linewidth=0.8, alpha=0.8)
    if p50 is not None:
        ax.plot(f, p50, color="tab:blue", linewidth=1.4, label="P50 (median)")
    return f


def _draw_spec(ax, spec: BreakpointSpec, label: str, style: dict):
    ax.plot(spec.frequency_hz, spec.asd, label=label, **style)


def _limit_y(ax, arrays):
    """Y limits from the data drawn (positive values), at most 8 decades below the top."""
    vals = np.concatenate([np.ravel(_positive(a)) for a in arrays if a is not None and np.size(a)])
    vals = vals[np.isfinite(vals)]
    if vals.size:
        top = vals.max()
        bottom = max(vals.min(), top * 1e-8)
        ax.set_ylim(bottom / 2.0, top * 3.0)


# --------------------------------------------------------------------------------------------
# figures
# --------------------------------------------------------------------------------------------
def plot_psd_bands(results, channel: str, out_path, *, show_specs=True) -> Path | None:
    """PSD percentile bands of one channel with the nominal response and the specs overlaid.

    Shaded P50..P95 and P95..P99 bands, the P50 line and the nominal (deterministic) response,
    log-log, [``psd_unit``] vs [Hz]. On acceleration channels the input spec and the unit's
    ``levels/<unit>_<kind>.csv`` acceleration specs (qualification, acceptance, blankets) are
    overlaid; on force channels the force-limit spec.

    Parameters
    ----------
    results : path-like, ResultsFolder or dict
        The results folder. Reads ``psd_percentiles.csv`` (``f_hz``, ``channel``, ``P50``,
        ``P95``, ``P99``), ``nominal_psd.csv`` (``f_hz``, ``<channel>``), ``levels/*.csv``,
        ``channels.csv`` (``psd_unit``) and ``study.toml`` (input spec).
    channel : str
        Channel name, e.g. ``"BOX-A/accel/z"``.
    out_path : path-like
        PNG to write.
    show_specs : bool
        Overlay the specs.

    Returns
    -------
    pathlib.Path or None
        The PNG, or None when ``psd_percentiles.csv`` has no rows for the channel.
    """
    res = as_results(results)
    pct = _rows(res.frame("psd_percentiles"), "channel", channel)
    if pct is None or "f_hz" not in pct:
        return None
    psd_unit, _ = res.channel_info(channel)
    fig = _figure()
    ax = fig.add_subplot()
    f = _draw_band(ax, pct)
    drawn = [pct[c].to_numpy(float) for c in ("P50", "P99") if c in pct]
    nom = res.frame("nominal_psd")
    if nom is not None and channel in nom and "f_hz" in nom:
        ax.plot(nom["f_hz"], _positive(nom[channel]), color="black", linestyle="--", linewidth=1.1,
                label="nominal")
        drawn.append(nom[channel].to_numpy(float))
    quantity = channel_quantity(channel)
    unit = channel.split("/")[0]
    if show_specs:
        specs = []
        if quantity == "accel":
            inp = res.input_spec()
            if inp is not None:
                specs.append((inp, f"input spec ({_fmt(inp.grms())} grms)", _SPEC_STYLE["input"]))
        blanket_i = 0
        for kind, ls in res.level_specs(unit).items():
            is_force = kind.startswith("force")
            if is_force != (quantity == "force") or quantity not in ("accel", "force"):
                continue
            style = _SPEC_STYLE.get(kind)
            if style is None:
                style = dict(color=_BLANKET_COLORS[blanket_i % len(_BLANKET_COLORS)], linestyle="-.", linewidth=1.5)
                blanket_i += 1
            rms_word = "Nrms" if is_force else "grms"
            specs.append((ls.spec, f"{ls.label} ({_fmt(ls.grms)} {rms_word})", style))
        for spec, label, style in specs:
            _draw_spec(ax, spec, label, style)
    _loglog(ax, f)
    _limit_y(ax, drawn + ([s.asd for s, _, _ in specs] if show_specs else []))
    ax.set_ylabel(f"PSD [{_unit_tex(psd_unit)}]")
    _title(ax, f"{channel}: percentile bands over the Monte Carlo samples")
    _legend(ax)
    return _save(fig, out_path)


def _accel_channel(res: ResultsFolder, unit: str):
    """The unit's level channel: from summary.csv (a unit on feet: its reference point), else its
    first ``<unit>/accel/`` channel."""
    pct = res.frame("psd_percentiles")
    if pct is None or "channel" not in pct:
        return None
    names = set(pct["channel"].astype(str))
    summ = res.frame("summary")
    if summ is not None and {"unit", "channel"} <= set(summ.columns):
        hit = [str(c) for u, c in zip(summ["unit"], summ["channel"]) if str(u) == unit and str(c) in names]
        if hit:
            return hit[0]
    for c in dict.fromkeys(pct["channel"].astype(str)):
        if c.startswith(f"{unit}/accel/"):
            return c
    return None


def plot_levels(results, unit: str, out_path) -> Path | None:
    """Blanket spec(s), statistical qualification spec and the coupled percentile band (issue 6).

    One log-log figure per unit: the P50..P95 band and P95 line of the unit's coupled interface
    acceleration, the acceptance (maximum expected level) and qualification specs, and every
    ``blanket_<x>dB`` (and other acceleration) spec, each labelled with its grms and, when
    ``levels/margins.csv`` has it, its over-test [dB] against the statistical spec.

    Parameters
    ----------
    results : path-like, ResultsFolder or dict
        Reads ``levels/<unit>_<kind>.csv``, ``levels/margins.csv`` (``unit``, ``spec``,
        ``over_test_db``) and ``psd_percentiles.csv``.
    unit : str
        Unit name.
    out_path : path-like
        PNG to write.

    Returns
    -------
    pathlib.Path or None
        None when the unit has no acceleration spec file.
    """
    res = as_results(results)
    specs = {k: s for k, s in res.level_specs(unit).items() if not k.startswith("force")}
    if not specs:
        return None
    margins = _rows(res.frame("levels/margins"), "unit", unit)
    fig = _figure()
    ax = fig.add_subplot()
    drawn = []
    channel = _accel_channel(res, unit)
    f_all = [s.spec.frequency_hz for s in specs.values()]
    if channel is not None:
        pct = _rows(res.frame("psd_percentiles"), "channel", channel)
        f_all.append(_draw_band(ax, pct, full=False))
        drawn += [pct[c].to_numpy(float) for c in ("P50", "P95") if c in pct]
    stat = res.frame(f"levels/statistic_{unit}")
    if stat is not None and {"frequency_hz", "statistic_g2_hz"} <= set(stat.columns):
        ax.plot(stat["frequency_hz"], _positive(stat["statistic_g2_hz"]), color="black", linewidth=1.0,
                label="statistic the specs envelope")
        drawn.append(stat["statistic_g2_hz"].to_numpy(float))
    blanket_i = 0
    for kind, ls in specs.items():
        style = _SPEC_STYLE.get(kind)
        if style is None:
            style = dict(color=_BLANKET_COLORS[blanket_i % len(_BLANKET_COLORS)], linestyle="-.", linewidth=1.8)
            blanket_i += 1
        label = f"{ls.label}: {_fmt(ls.grms)} grms"
        if margins is not None and "spec" in margins:
            row = margins[margins["spec"].astype(str).isin((kind, ls.label))]
            db_col = _col(margins, "over_test_db", "margin_grms_db", "margin_db")
            if len(row) and db_col is not None and np.isfinite(row[db_col].iloc[0]):
                label += f" ({row[db_col].iloc[0]:+.1f} dB vs qualification)"
        _draw_spec(ax, ls.spec, label, style)
        drawn.append(ls.spec.asd)
    f_all = np.concatenate(f_all)
    _loglog(ax, f_all)
    _limit_y(ax, drawn)
    ax.set_ylabel(f"Acceleration PSD [{_unit_tex('g^2/Hz')}]")
    _title(ax, f"{unit}: statistical vs blanket-factor specs" + (f" ({channel})" if channel else ""))
    _legend(ax)
    return _save(fig, out_path)


def plot_rms_histogram(results, channel: str, out_path) -> Path | None:
    """Histogram of the Monte Carlo rms of one channel with the statistical limits marked.

    Parameters
    ----------
    results : path-like, ResultsFolder or dict
        Reads ``rms_histograms.csv`` (``channel``, ``bin_lower``, ``bin_upper``, ``count``), else
        ``samples_rms_monte_carlo.csv`` (``<channel>`` column); the limits from
        ``statistical_limits.csv`` (``channel``, ``label``, ``value``), else the ``limit:<label>``
        columns of ``rms_statistics.csv``; ``nominal`` and ``P95`` of ``rms_statistics.csv``
        (or ``nominal_rms.csv``).
    channel : str
        Channel name.
    out_path : path-like
        PNG to write.

    Returns
    -------
    pathlib.Path or None
        None when neither histogram nor samples exist for the channel.
    """
    res = as_results(results)
    _, rms_unit = res.channel_info(channel)
    hist = _rows(res.frame("rms_histograms"), "channel", channel)
    if hist is not None and {"bin_lower", "bin_upper", "count"} <= set(hist.columns):
        lo, hi, counts = (hist[c].to_numpy(float) for c in ("bin_lower", "bin_upper", "count"))
    else:
        samples = res.frame("samples_rms_monte_carlo")
        if samples is None or channel not in samples:
            return None
        x = pd.to_numeric(samples[channel], errors="coerce").dropna().to_numpy(float)
        if x.size == 0:
            return None
        counts, edges = np.histogram(x, bins=min(30, max(5, int(np.sqrt(x.size)))))
        lo, hi = edges[:-1], edges[1:]
    fig = _figure()
    ax = fig.add_subplot()
    ax.bar(lo, counts, width=hi - lo, align="edge", color="tab:blue", alpha=0.55, edgecolor="white",
           label=f"Monte Carlo samples (n = {int(np.sum(counts))})")
    lines = []
    stats = _rows(res.frame("rms_statistics"), "channel", channel)
    nominal = None
    if stats is not None and "nominal" in stats:
        nominal = float(stats["nominal"].iloc[0])
    else:
        nr = _rows(res.frame("nominal_rms"), "channel", channel)
        if nr is not None and "rms" in nr:
            nominal = float(nr["rms"].iloc[0])
    if nominal is not None:
        lines.append(("nominal", nominal))
    if stats is not None and "P95" in stats:
        lines.append(("P95 (sample)", float(stats["P95"].iloc[0])))
    limits = _rows(res.frame("statistical_limits"), "channel", channel)
    if limits is not None and {"label", "value"} <= set(limits.columns):
        lines += [(str(r.label), float(r.value)) for r in limits.itertuples()]
    elif stats is not None:
        lines += [(c.split(":", 1)[1], float(stats[c].iloc[0])) for c in stats.columns if c.startswith("limit:")]
    styles = ["--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1))]
    colors = ["black", "tab:orange", "tab:red", "tab:purple", "tab:green", "tab:brown", "tab:pink"]
    for i, (label, value) in enumerate(lines):
        if not np.isfinite(value):
            continue
        ax.axvline(value, color=colors[i % len(colors)], linestyle=styles[i % len(styles)], linewidth=1.6,
                   label=f"{label} = {_fmt(value)} {rms_unit}")
    ax.set_ylim(0.0, max(1.0, float(np.max(counts))) * 1.08)
    ax.set_xlabel(f"Overall rms [{rms_unit}]")
    ax.set_ylabel("Samples per bin [-]")
    _title(ax, f"{channel}: rms over the Monte Carlo samples")
    ax.grid(True, axis="y", alpha=0.4)
    _legend(ax)
    return _save(fig, out_path)


def _sobol_rows(res, name, channel):
    t = res.frame(name)
    if t is None:
        return None
    return _rows(t, _col(t, "channel", "output"), channel)


def plot_sobol_bars(results, channel: str, out_path, *, top=12) -> Path | None:
    """First-order and total Sobol' indices of one output with their confidence intervals.

    Horizontal bars, S1 and ST side by side per parameter, error bars from ``S1_conf`` and
    ``ST_conf``, the ``top`` parameters by ST.

    Parameters
    ----------
    results : path-like, ResultsFolder or dict
        Reads ``sobol_rms.csv`` (``channel`` (or ``output``), ``parameter``, ``S1``, ``S1_conf``,
        ``ST``, ``ST_conf``).
    channel : str
        Output channel.
    out_path : path-like
        PNG to write.
    top : int
        Most parameters shown.

    Returns
    -------
    pathlib.Path or None
        None when ``sobol_rms.csv`` has no rows for the channel.
    """
    res = as_results(results)
    rows = _sobol_rows(res, "sobol_rms", channel)
    if rows is None or not {"parameter", "S1", "ST"} <= set(rows.columns):
        return None
    rows = rows.sort_values("ST", ascending=False, kind="stable").head(top).iloc[::-1]
    y = np.arange(len(rows))
    h = 0.38
    fig = _figure()
    ax = fig.add_subplot()
    err1 = rows["S1_conf"].to_numpy(float) if "S1_conf" in rows else None
    errt = rows["ST_conf"].to_numpy(float) if "ST_conf" in rows else None
    ax.barh(y + h / 2, rows["ST"], height=h, xerr=errt, color="tab:red", alpha=0.8, capsize=3,
            label="total order $S_T$")
    ax.barh(y - h / 2, rows["S1"], height=h, xerr=err1, color="tab:blue", alpha=0.8, capsize=3,
            label="first order $S_1$")
    ax.set_yticks(y, [str(p) for p in rows["parameter"]], fontsize=9)
    ax.axvline(0.0, color="black", linewidth=0.8)
    hi = float(np.nanmax(np.r_[rows["ST"].to_numpy(float) + (0 if errt is None else errt), 1.0]))
    lo = float(np.nanmin(np.r_[rows["S1"].to_numpy(float) - (0 if err1 is None else err1), 0.0]))
    ax.set_xlim(min(lo * 1.1, -0.02), max(hi * 1.05, 1.0))
    ax.set_xlabel("Sobol' index [-] (bars: estimate, whiskers: confidence interval)")
    _title(ax, f"{channel} rms: Sobol' indices (top {len(rows)} by $S_T$)")
    ax.grid(True, axis="x", alpha=0.4)
    _legend(ax)
    return _save(fig, out_path)


def plot_sobol_map(results, channel: str, out_path, *, top=12) -> Path | None:
    """Total Sobol' index per frequency band and parameter as a heat map.

    Parameters
    ----------
    results : path-like, ResultsFolder or dict
        Reads ``sobol_bands.csv`` (``channel``, ``band_center_hz``, ``parameter``, ``ST``).
    channel : str
        Output channel (usually ``<unit>/accel/<dof>``).
    out_path : path-like
        PNG to write.
    top : int
        Most parameters shown (largest peak ST over the bands).

    Returns
    -------
    pathlib.Path or None
        None when ``sobol_bands.csv`` has no rows for the channel.
    """
    res = as_results(results)
    rows = _sobol_rows(res, "sobol_bands", channel)
    if rows is None or not {"band_center_hz", "parameter", "ST"} <= set(rows.columns):
        return None
    grid = rows.pivot_table(index="parameter", columns="band_center_hz", values="ST", aggfunc="mean", sort=True)
    order = grid.max(axis=1).sort_values(ascending=False, kind="stable").index[:top]
    grid = grid.loc[order]
    fig = _figure()
    ax = fig.add_subplot()
    image = ax.imshow(np.clip(grid.to_numpy(float), 0.0, 1.0), aspect="auto", cmap="viridis", vmin=0.0, vmax=1.0,
                      interpolation="nearest")
    bands = grid.columns.to_numpy(float)
    step = max(1, math.ceil(len(bands) / 12))
    ticks = np.arange(0, len(bands), step)
    ax.set_xticks(ticks, [_band_label(b) for b in bands[ticks]], rotation=45, ha="right", fontsize=8)
    ax.set_yticks(np.arange(len(grid)), [str(p) for p in grid.index], fontsize=9)
    ax.set_xlabel("Band centre frequency [Hz]")
    _title(ax, f"{channel}: total Sobol' index $S_T$ per frequency band")
    fig.colorbar(image, ax=ax, label="$S_T$ [-]")
    return _save(fig, out_path)


def plot_morris(results, output: str, out_path) -> Path | None:
    """Morris screening: mu* against sigma with parameter labels.

    Parameters
    ----------
    results : path-like, ResultsFolder or dict
        Reads ``morris.csv`` (``output``, ``parameter``, ``mu_star``, ``sigma``, optional
        ``mu_star_conf``) and ``channels.csv`` (``rms_unit``).
    output : str
        Output channel.
    out_path : path-like
        PNG to write.

    Returns
    -------
    pathlib.Path or None
        None when ``morris.csv`` has no rows for the output.
    """
    res = as_results(results)
    rows = _sobol_rows(res, "morris", output)
    if rows is None or not {"parameter", "mu_star", "sigma"} <= set(rows.columns):
        return None
    _, rms_unit = res.channel_info(output)
    mu, sigma = rows["mu_star"].to_numpy(float), rows["sigma"].to_numpy(float)
    fig = _figure()
    ax = fig.add_subplot()
    xerr = rows["mu_star_conf"].to_numpy(float) if "mu_star_conf" in rows else None
    ax.errorbar(mu, sigma, xerr=xerr, fmt="o", color="tab:blue", ecolor="0.6", capsize=3, label="parameters")
    top = float(np.nanmax(np.r_[mu + (0 if xerr is None else np.nan_to_num(xerr)), sigma, 1e-12])) * 1.15
    line = np.array([0.0, top])
    ax.plot(line, line, color="0.4", linestyle="--", linewidth=1, label=r"$\sigma = \mu^*$")
    ax.plot(line, 0.1 * line, color="0.6", linestyle=":", linewidth=1, label=r"$\sigma = 0.1\,\mu^*$")
    order = np.argsort(-mu)
    for rank, i in enumerate(order[:15]):
        ax.annotate(str(rows["parameter"].iloc[i]), (mu[i], sigma[i]), xytext=(5, 4 if rank % 2 == 0 else -10),
                    textcoords="offset points", fontsize=8)
    ax.set_xlim(0.0, top)
    ax.set_ylim(0.0, top)
    ax.set_xlabel(rf"$\mu^*$, mean absolute elementary effect [{rms_unit}]")
    ax.set_ylabel(rf"$\sigma$, std of the elementary effects [{rms_unit}]")
    _title(ax, f"{output} rms: Morris screening")
    ax.grid(True, alpha=0.4)
    _legend(ax)
    return _save(fig, out_path)


def plot_sobol_convergence(results, channel: str, out_path, *, top=6) -> Path | None:
    """Convergence of the total Sobol' indices with the base sample size N.

    Parameters
    ----------
    results : path-like, ResultsFolder or dict
        Reads ``sobol_convergence.csv`` (``channel``, ``n_base``, ``parameter``, ``ST``,
        ``ST_conf``).
    channel : str
        Output channel.
    out_path : path-like
        PNG to write.
    top : int
        Parameters shown (largest ST at the largest N).

    Returns
    -------
    pathlib.Path or None
        None when ``sobol_convergence.csv`` has no rows for the channel.
    """
    res = as_results(results)
    rows = _sobol_rows(res, "sobol_convergence", channel)
    if rows is None or not {"n_base", "parameter", "ST"} <= set(rows.columns):
        return None
    last = rows[rows["n_base"] == rows["n_base"].max()].sort_values("ST", ascending=False, kind="stable")
    params = list(last["parameter"].astype(str))[:top]
    fig = _figure()
    ax = fig.add_subplot()
    colors = ["tab:red", "tab:blue", "tab:green", "tab:orange", "tab:purple", "tab:brown", "tab:pink", "tab:olive"]
    for i, p in enumerate(params):
        r = rows[rows["parameter"].astype(str) == p].sort_values("n_base")
        n = r["n_base"].to_numpy(float)
        st = r["ST"].to_numpy(float)
        c = colors[i % len(colors)]
        ax.plot(n, st, marker="o", color=c, label=p)
        if "ST_conf" in r:
            conf = r["ST_conf"].to_numpy(float)
            ax.fill_between(n, st - conf, st + conf, color=c, alpha=0.12, linewidth=0)
    ax.set_xscale("log", base=2)
    ns = np.unique(rows["n_base"].to_numpy(float))
    ax.set_xticks(ns, [f"{int(v)}" for v in ns])
    ax.minorticks_off()
    ax.axhline(0.0, color="black", linewidth=0.8)
    ax.set_xlabel("Base sample size N [-]")
    ax.set_ylabel("Total-order index $S_T$ [-] (band: confidence interval)")
    _title(ax, f"{channel} rms: convergence of the Sobol' indices")
    ax.grid(True, alpha=0.4)
    _legend(ax)
    return _save(fig, out_path)


def _unit_rows(res: ResultsFolder):
    """Per unit: the test spec and the blanket spec it replaces, from ``summary.csv`` and the
    level files (``unit, axis, test, test_grms, notched_grms, blanket, blanket_grms``)."""
    s = res.frame("summary")
    if s is None or s.empty or "unit" not in s:
        return []
    out = []
    for r in s.to_dict("records"):
        unit = str(r["unit"])
        specs = res.level_specs(unit)
        test = specs.get("qualification")
        test_grms = test.grms if test is not None else r.get("qualification_grms")
        notched = specs.get("qualification_notched")
        blanket = r.get("blanket_spec")
        blanket_grms = r.get("blanket_grms")
        if blanket is None or (isinstance(blanket, float) and not np.isfinite(blanket)):
            kinds = [k for k in specs if k.startswith("blanket_")]
            if kinds:
                blanket, blanket_grms = specs[kinds[0]].label, specs[kinds[0]].grms
        channel = str(r.get("channel") or "")
        axis = channel.rsplit("/", 1)[-1].rsplit(".", 1)[-1] if channel else ""
        out.append({"unit": unit, "axis": axis, "test": "qualification" if test is not None else "",
                    "test_grms": _num(test_grms), "notched_grms": None if notched is None else notched.grms,
                    "blanket": "" if blanket is None else spec_label(blanket), "blanket_grms": _num(blanket_grms)})
    return out


def _num(v):
    try:
        v = float(v)
    except (TypeError, ValueError):
        return float("nan")
    return v


def plot_executive(results, out_path) -> Path | None:
    """Per unit: the grms of the statistical test spec (and its notched form) against the blanket
    spec it replaces, as grouped horizontal bars labelled with the difference [dB].

    Returns None without ``summary.csv`` or without any test spec grms.
    """
    res = as_results(results)
    rows = [r for r in _unit_rows(res) if np.isfinite(r["test_grms"])]
    if not rows:
        return None
    fig = _figure()
    ax = fig.add_subplot()
    y = np.arange(len(rows))[::-1]
    h = 0.38
    test = np.array([r["test_grms"] for r in rows])
    blanket = np.array([r["blanket_grms"] for r in rows])
    ax.barh(y + h / 2, blanket, height=h, color="tab:purple", alpha=0.8, label="blanket spec it replaces")
    ax.barh(y - h / 2, test, height=h, color="tab:red", alpha=0.8, label="statistical qualification")
    notched = np.array([np.nan if r["notched_grms"] is None else r["notched_grms"] for r in rows])
    if np.isfinite(notched).any():
        ax.plot(notched, y - h / 2, "|", color="black", markersize=12, markeredgewidth=2,
                label="qualification notched")
    top = float(np.nanmax(np.r_[test, blanket]))
    for yi, t, b in zip(y, test, blanket):
        if np.isfinite(t) and np.isfinite(b) and b > 0:
            ax.annotate(f"{20 * np.log10(t / b):+.1f} dB", (max(t, b), yi), xytext=(4, -3),
                        textcoords="offset points", fontsize=8)
    ax.set_xlim(0.0, top * 1.18)
    ax.set_yticks(y, [f"{r['unit']} {r['axis']}".strip() for r in rows], fontsize=9)
    ax.set_xlabel("Overall level [grms]")
    _title(ax, "Test spec against the blanket spec it replaces (label: test vs blanket, dB)")
    ax.grid(True, axis="x", alpha=0.4)
    _legend(ax)
    return _save(fig, out_path)


def coupled_vs_bare_channels(results, unit: str) -> tuple[str, str] | None:
    """``(<unit>/accel/<dof>, <unit>/free_accel/<dof>)`` when both have data to draw, else None."""
    res = as_results(results)
    pct = res.frame("psd_percentiles")
    nom = res.frame("nominal_psd")
    coupled = _accel_channel(res, unit)
    if coupled is None:
        return None
    if f"{unit}/accel/" in coupled:
        bare = coupled.replace(f"{unit}/accel/", f"{unit}/free_accel/", 1)
    else:  # a unit on feet: its reference point against the bare carrier at its first foot on that axis
        axis = coupled.rsplit(".", 1)[-1]
        frees = [c for c in (res.channels() or []) if c.startswith(f"{unit}/free_accel/") and c.endswith(f".{axis}")]
        if not frees:
            return None
        bare = frees[0]
    have_bare = (pct is not None and _rows(pct, "channel", bare) is not None) or (nom is not None and bare in nom)
    return (coupled, bare) if have_bare else None


def plot_coupled_vs_bare(results, unit: str, out_path) -> Path | None:
    """The unit's coupled interface acceleration PSD over the bare-carrier (hard-mounted) one.

    Nominal lines and, when present, the P50..P95 bands over the Monte Carlo samples, of
    ``<unit>/accel/<dof>`` (unit mounted: the coupled environment) and
    ``<unit>/free_accel/<dof>`` (the carrier at the interface without the unit, as a blanket
    practice would take it). Returns None when either channel is absent.
    """
    res = as_results(results)
    pct = res.frame("psd_percentiles")
    nom = res.frame("nominal_psd")
    pair = coupled_vs_bare_channels(res, unit)
    if pair is None:
        return None
    coupled, bare = pair
    fig = _figure()
    ax = fig.add_subplot()
    drawn, fs = [], []
    for ch, color, name in ((bare, "tab:gray", "bare carrier (hard-mounted)"), (coupled, "tab:blue", "coupled")):
        rows = _rows(pct, "channel", ch) if pct is not None else None
        if rows is not None and {"f_hz", "P50", "P95"} <= set(rows.columns):
            f = rows["f_hz"].to_numpy(float)
            ax.fill_between(f, _positive(rows["P50"]), _positive(rows["P95"]), color=color, alpha=0.3, linewidth=0,
                            label=f"{name}: P50-P95")
            drawn += [rows["P95"].to_numpy(float), rows["P50"].to_numpy(float)]
            fs.append(f)
        if nom is not None and ch in nom and "f_hz" in nom:
            ax.plot(nom["f_hz"], _positive(nom[ch]), color=color, linewidth=1.3, label=f"{name}: nominal")
            drawn.append(nom[ch].to_numpy(float))
            fs.append(nom["f_hz"].to_numpy(float))
    _loglog(ax, np.concatenate(fs))
    _limit_y(ax, drawn)
    ax.set_ylabel(f"Acceleration PSD [{_unit_tex('g^2/Hz')}]")
    _title(ax, f"{unit}: coupled interface PSD over the bare-carrier PSD ({coupled.rsplit('/', 1)[-1]})")
    _legend(ax)
    return _save(fig, out_path)
