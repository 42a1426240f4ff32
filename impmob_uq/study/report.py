"""The self-contained report of a results folder: ``report.html`` and ``report.md``.

A leaf of the study layer, built only from the files of the results folder
(``docs/results_folder.md``), so ``impmob-uq report <folder>`` can rebuild it at any time. The
document is a list of blocks (headings, paragraphs, tables, warnings, figures) rendered twice:
Markdown (figures linked as ``plots/<name>.png``) and HTML (inline CSS, figures embedded as base64
data URIs, no external asset). Sections whose optional input file is absent are replaced by a
note. The build is atomic: everything is written under a temporary folder inside the results
folder and moved into place (``os.replace``) only when every figure and both documents exist, so
a failure leaves the previous report (or none) untouched.
"""

from __future__ import annotations

import base64
import html
import math
import os
import re
import shutil
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from impmob_uq.errors import InputError
from impmob_uq.study import plots as _plots

__all__ = ["build_report", "format_number", "format_db", "html_to_pdf", "find_chromium"]

#: quantities whose channels get per-channel figures (modal and free_accel channels are many)
DEFAULT_QUANTITIES = ("accel", "force")
_TOP_SOBOL = 8


# --------------------------------------------------------------------------------------------
# number formatting
# --------------------------------------------------------------------------------------------
def _folder_label(path, name):
    """The results folder's published name (a run builds its report in ``.<name>.partial``)."""
    if path is None:
        return ""
    n = path.name
    return f"results/{name}" if n.startswith(".") and n.endswith(".partial") else n


def format_number(x, digits: int = 3) -> str:
    """A number to ``digits`` significant digits, as engineers write it.

    Plain notation from 1e-3 to 1e6 (``14.1``, ``0.160``, ``1230``), scientific outside
    (``9.14e-05``); integers stay integers; NaN/None/empty give ``""``; booleans ``yes``/``no``;
    text passes through.

    Parameters
    ----------
    x : object
        Value.
    digits : int
        Significant digits [-].

    Returns
    -------
    str
    """
    if x is None or (isinstance(x, str) and not x.strip()):
        return ""
    if isinstance(x, (bool, np.bool_)):
        return "yes" if x else "no"
    if isinstance(x, str):
        return x
    if isinstance(x, (int, np.integer)):
        return str(int(x))
    try:
        v = float(x)
    except (TypeError, ValueError):
        return str(x)
    if not math.isfinite(v):
        return "" if math.isnan(v) else ("inf" if v > 0 else "-inf")
    if v == 0:
        return "0"
    rounded = float(f"{v:.{digits - 1}e}")  # round to significant digits first (9.996 -> 10.0)
    mag = math.floor(math.log10(abs(rounded)))
    if mag >= 6 or mag < -3:
        return f"{rounded:.{digits - 1}e}"
    if mag >= digits - 1:
        return f"{rounded:.0f}"
    return f"{rounded:.{digits - 1 - mag}f}"


def format_db(x) -> str:
    """A level difference in dB with its sign and one decimal, e.g. ``+1.8``, ``-8.2``."""
    try:
        v = float(x)
    except (TypeError, ValueError):
        return "" if x is None else str(x)
    if not math.isfinite(v):
        return ""
    out = f"{v:+.1f}"
    return "0.0" if out in ("+0.0", "-0.0") else out


def _cell(column: str, value) -> str:
    name = column.lower()
    if name.endswith("_db") or name.endswith("db_oct") or name.endswith("[db]") or "[db" in name:
        return format_db(value)
    if name in ("sample", "n", "rank", "count", "n_base", "rows") and _is_number(value):
        return str(int(value))
    return format_number(value)


def _is_number(v) -> bool:
    try:
        return math.isfinite(float(v)) and not isinstance(v, (bool, np.bool_, str))
    except (TypeError, ValueError):
        return False


# --------------------------------------------------------------------------------------------
# the document model
# --------------------------------------------------------------------------------------------
@dataclass
class _Heading:
    text: str
    level: int = 2


@dataclass
class _Para:
    text: str
    note: bool = False


@dataclass
class _Warning:
    title: str
    lines: list = field(default_factory=list)


@dataclass
class _Table:
    header: list
    rows: list
    caption: str = ""
    numeric: list | None = None  # per column: right-align (numbers) or not


@dataclass
class _Group:
    """Tables shown side by side in HTML (one after the other in Markdown)."""

    tables: list = field(default_factory=list)


@dataclass
class _Figure:
    path: Path  # the PNG in the build folder
    rel: str  # "plots/<name>.png"
    caption: str


def _table(frame: pd.DataFrame, labels: dict | None = None, caption: str = "", formats: dict | None = None):
    labels = labels or {}
    formats = formats or {}
    header = [labels.get(c, c) for c in frame.columns]
    rows = [[formats[c](v) if c in formats else _cell(c, v) for c, v in zip(frame.columns, r)]
            for r in frame.itertuples(index=False)]
    numeric = [pd.api.types.is_numeric_dtype(frame[c]) and not pd.api.types.is_bool_dtype(frame[c])
               for c in frame.columns]
    return _Table(header, rows, caption, numeric)


def _align(b: _Table, i: int) -> bool:
    """True if column ``i`` is right-aligned (numbers)."""
    if b.numeric is not None and i < len(b.numeric):
        return b.numeric[i]
    return i > 0 and all(_looks_numeric(r[i]) for r in b.rows)


def _looks_numeric(text) -> bool:
    word = str(text).split(" ")[0]
    if not word:
        return True
    try:
        float(word)
        return True
    except ValueError:
        return False


def _anchor(text: str) -> str:
    return "".join(ch.lower() if ch.isalnum() else "-" for ch in text).strip("-")


_CSS = """
body{font-family:-apple-system,"Segoe UI",Helvetica,Arial,sans-serif;max-width:1100px;margin:2em auto;
padding:0 1.5em;color:#1d2330;line-height:1.45;font-size:15px}
h1{font-size:1.9em;border-bottom:3px solid #1d4e89;padding-bottom:.25em;margin-bottom:.3em}
h2{font-size:1.4em;color:#1d4e89;border-bottom:1px solid #c9d3e0;padding-bottom:.15em;margin-top:2em}
h3{font-size:1.15em;margin-top:1.5em}
table{border-collapse:collapse;margin:.6em 0 1.2em;font-size:13px;max-width:100%}
caption{caption-side:top;text-align:left;font-weight:600;padding:.2em 0;color:#33415c}
th,td{border:1px solid #c9d3e0;padding:.28em .6em;text-align:right;vertical-align:top;overflow-wrap:break-word}
th{background:#eef2f8;font-weight:600}
th.l,td.l{text-align:left}
tr:nth-child(even) td{background:#f8fafc}
.note{color:#5b6472;font-style:italic}
.warning{border:3px solid #c0392b;background:#fdecea;color:#7b1d12;padding:.7em 1em;margin:1em 0;
border-radius:4px}
.warning strong{font-size:1.1em}
.warning ul{margin:.3em 0 0 1.2em;padding:0}
.group{display:flex;flex-wrap:wrap;gap:0 1.6em;align-items:flex-start}
.group table{margin-top:.2em}
figure{margin:1.2em 0;text-align:center}
figure img{max-width:100%;height:auto;border:1px solid #d8dee8}
figcaption{font-size:13px;color:#33415c;margin-top:.3em}
nav ul{columns:2;font-size:14px}
code{background:#eef2f8;padding:0 .25em;border-radius:3px}
@page{size:A4;margin:12mm 10mm}
@media print{body{max-width:none;margin:0;padding:0;font-size:10.5px}table{font-size:9px}
th,td{padding:.15em .35em}h2{page-break-before:auto;page-break-after:avoid}h3{page-break-after:avoid}
caption{page-break-after:avoid}tr,figure,.warning{page-break-inside:avoid}
figure img{max-width:100%;max-height:120mm}nav{display:none}.group{display:block}}
"""


def _html_table(b: _Table) -> str:
    esc = html.escape
    cap = f"<caption>{esc(b.caption)}</caption>" if b.caption else ""
    cls = ['' if _align(b, i) else ' class="l"' for i in range(len(b.header))]
    head = "".join(f"<th{cls[i]}>{esc(str(h))}</th>" for i, h in enumerate(b.header))
    body = "".join("<tr>" + "".join(f"<td{cls[i]}>{esc(str(c))}</td>" for i, c in enumerate(r)) + "</tr>"
                   for r in b.rows)
    return f"<table>{cap}<thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _render_html(title: str, blocks: list) -> str:
    esc = html.escape
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">',
           f"<title>{esc(title)}</title>", f"<style>{_CSS}</style></head><body>"]
    toc = [b for b in blocks if isinstance(b, _Heading) and b.level == 2]
    for i, b in enumerate(blocks):
        if isinstance(b, _Heading):
            out.append(f'<h{b.level} id="{_anchor(b.text)}">{esc(b.text)}</h{b.level}>')
            if b.level == 1 and toc:
                items = "".join(f'<li><a href="#{_anchor(h.text)}">{esc(h.text)}</a></li>' for h in toc)
                out.append(f"<nav><ul>{items}</ul></nav>")
        elif isinstance(b, _Para):
            out.append(f'<p class="note">{esc(b.text)}</p>' if b.note else f"<p>{esc(b.text)}</p>")
        elif isinstance(b, _Warning):
            items = "".join(f"<li>{esc(line)}</li>" for line in b.lines)
            out.append(f'<div class="warning" role="alert"><strong>&#9888; {esc(b.title)}</strong>'
                       + (f"<ul>{items}</ul>" if items else "") + "</div>")
        elif isinstance(b, _Table):
            out.append(_html_table(b))
        elif isinstance(b, _Group):
            out.append('<div class="group">' + "".join(_html_table(t) for t in b.tables) + "</div>")
        elif isinstance(b, _Figure):
            data = base64.b64encode(b.path.read_bytes()).decode("ascii")
            out.append(f'<figure><img src="data:image/png;base64,{data}" alt="{esc(b.caption)}">'
                       f"<figcaption>{esc(b.caption)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


def _md_cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _md_table(b: _Table) -> str:
    lines = [f"**{b.caption}**", ""] if b.caption else []
    lines.append("| " + " | ".join(_md_cell(h) for h in b.header) + " |")
    lines.append("|" + "|".join("---:" if _align(b, i) else ":---" for i in range(len(b.header))) + "|")
    lines += ["| " + " | ".join(_md_cell(c) for c in r) + " |" for r in b.rows]
    return "\n".join(lines)


def _render_md(blocks: list) -> str:
    out = []
    for b in blocks:
        if isinstance(b, _Heading):
            out.append("#" * b.level + " " + b.text)
        elif isinstance(b, _Para):
            out.append(f"*{b.text}*" if b.note else b.text)
        elif isinstance(b, _Warning):
            out.append("\n".join([f"> **WARNING: {b.title}**", ">"] + [f"> - {line}" for line in b.lines]))
        elif isinstance(b, _Table):
            out.append(_md_table(b))
        elif isinstance(b, _Group):
            out.extend(_md_table(t) for t in b.tables)
        elif isinstance(b, _Figure):
            out.append(f"![{_md_cell(b.caption)}]({b.rel})\n\n*{b.caption}*")
    return "\n\n".join(out) + "\n"


# --------------------------------------------------------------------------------------------
# sections
# --------------------------------------------------------------------------------------------
#: column -> header, one style everywhere: "Name [unit]"
_LABELS = {
    "unit": "Unit", "channel": "Channel", "spec": "Spec", "kind": "Kind", "parameter": "Parameter",
    "nominal_grms": "Nominal [grms]", "mean_grms": "Mean [grms]", "P95_grms": "P95 [grms]", "p95_grms": "P95 [grms]",
    "mpe_grms": "Statistic (MPE) [grms]", "acceptance_grms": "Acceptance [grms]",
    "qualification_grms": "Qualification [grms]", "blanket_spec": "Blanket spec", "blanket_grms": "Blanket [grms]",
    "overtest_db": "Blanket vs qualification [dB]", "over_test_db": "Blanket vs qualification [dB]",
    "undercovers": "Below the statistic somewhere in the band", "force_limit_rms_n": "Force limit [N rms]",
    "c2_at_f0": "C² at f0 [-]", "max_notch_db": "Deepest notch [dB]", "top_parameter": "Top parameter (ST)",
    "top_ST": "Its ST [-]", "statistic_rms": "Statistic [rms]", "spec_rms": "Spec [rms]",
    "excess_rms_db": "Excess in rms [dB]", "max_excess_db": "Max excess [dB]", "max_excess_hz": "At [Hz]",
    "min_excess_db": "Min excess [dB]", "max_notch_depth_db": "Deepest notch [dB]", "n_breakpoints": "Breakpoints [-]",
    "quantity": "Quantity", "rms_unit": "Rms unit", "n_sigma": "n sigma [-]", "total_mass_kg": "Mass [kg]",
    "primary_frequency_hz": "f0 [Hz]", "q": "Q [-]", "nominal": "Nominal", "mean": "Mean", "std": "Std",
    "p50": "P50", "p95": "P95", "statistic_value": "Statistic", "blanket_miles": "Blanket by Miles",
    "mass_acceleration_curve": "Mass-acceleration curve", "dof": "DOF", "input": "Input",
    "value_or_file": "Value or file", "provenance": "Provenance", "cov": "CoV [-]",
    "mean_plus_3sigma": "Mean + 3 sigma", "level_name": "Spec", "level": "Level [rms]",
    "probability": "P(exceeded) [-]", "ci_lower": "CI lower [-]", "ci_upper": "CI upper [-]",
    "confidence": "Confidence [-]", "what": "Event", "label": "Label", "beta": "Coverage beta [-]",
    "gamma": "Confidence gamma [-]", "n": "n [-]", "factor": "Factor k [-]", "value": "Value", "rank": "Rank",
    "frequency_hz": "Frequency [Hz]", "slope_db_oct": "Slope [dB/oct]", "notch_depth_db": "Notch depth [dB]",
    "unnotched_asd": "Unnotched ASD [g²/Hz]", "design": "Design", "sample": "Sample", "message": "Message",
    "mu_star": "mu* [rms]", "mu_star_conf": "mu* conf [rms]", "mu": "mu [rms]", "sigma": "sigma [rms]",
    "semi_empirical_c2": "C² semi-empirical [-]", "simple_two_dof_c2": "C² two-DOF [-]",
    "accel_spec_grms_g": "Qualification [grms]", "notched_grms_g": "Notched [grms]",
    "max_notch_frequency_hz": "At [Hz]", "slope_limit_db_oct": "Slope limit ± [dB/oct]",
    "max_breakpoints": "Breakpoints allowed [-]", "target": "Target", "mode": "Mode", "distribution": "Distribution",
    "lower": "Lower", "upper": "Upper", "group": "Group", "note": "Note",
}
_SUFFIX_UNITS = (("_db_oct", "dB/oct"), ("_g2_hz", "g²/Hz"), ("_n2_hz", "N²/Hz"), ("_grms_g", "grms"),
                 ("_grms", "grms"), ("_hz", "Hz"), ("_db", "dB"), ("_kg", "kg"), ("_rms_n", "N rms"), ("_n", "N"),
                 ("_g", "g"))
#: widest table (columns) before it is split into several with the key columns repeated
_MAX_COLUMNS = 9


def _label(column: str) -> str:
    """Header of a column: the known label, else ``Words [unit]`` from the name's unit suffix."""
    if column in _LABELS:
        return _LABELS[column]
    if column.startswith("limit:"):
        return column.split(":", 1)[1]
    for suffix, unit in _SUFFIX_UNITS:
        if column.endswith(suffix) and len(column) > len(suffix):
            words = column[: -len(suffix)].replace("_", " ")
            return f"{words[0].upper()}{words[1:]} [{unit}]"
    words = column.replace("_", " ")
    return words[:1].upper() + words[1:]


def _one_value(frame: pd.DataFrame, column: str):
    """The single value of a column (for a caption), or None when it varies or is absent."""
    if column not in frame:
        return None
    values = frame[column].dropna().astype(str).unique()
    return values[0] if len(values) == 1 else None


def _split_tables(frame: pd.DataFrame, caption: str, keys=("unit",), formats=None, max_columns=_MAX_COLUMNS,
                  note: str = ""):
    """One table, or several (the key columns repeated) when it is wider than ``max_columns``,
    so that every table fits a printed page; ``note`` (e.g. the long statistic string) goes into
    the first caption only."""
    keys = [k for k in keys if k in frame.columns]
    rest = [c for c in frame.columns if c not in keys]
    width = max(1, max_columns - len(keys))
    parts = [rest[i:i + width] for i in range(0, len(rest), width)] or [[]]
    out = []
    for i, cols in enumerate(parts):
        cap = caption if len(parts) == 1 else f"{caption} ({i + 1} of {len(parts)})"
        cap += note if i == 0 else ""
        sub = frame[keys + cols]
        out.append(_table(sub, {c: _label(c) for c in sub.columns}, cap, formats))
    return out


def _flag(value) -> bool | None:
    """A yes/no flag from a number (< 0 means yes) or a boolean column; None if unknown."""
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)) or isinstance(value, str):
        return _truthy(value)
    try:
        v = float(value)
    except (TypeError, ValueError):
        return None
    return None if math.isnan(v) else v < 0


#: the two flags of a blanket spec, defined once and used by name everywhere
FLAG_GRMS = "Under-tests in grms"
FLAG_BAND = "Below the statistic somewhere in the band"
_FLAG_TEXT = (f"{FLAG_GRMS}: the blanket spec's overall grms is below the statistical qualification grms. "
              f"{FLAG_BAND}: the blanket spec's ASD is below the statistic (the per-frequency maximum expected "
              "level the acceptance spec envelopes) at one frequency or more, whatever its grms.")


def _margin_row(margins, unit, spec):
    if margins is None or "unit" not in margins:
        return None
    rows = margins[(margins["unit"].astype(str) == str(unit))
                   & margins[_plots._col(margins, "spec") or "unit"].astype(str).map(_plots.spec_label)
                   .eq(_plots.spec_label(spec))]
    return rows.iloc[0].to_dict() if len(rows) else None


def _blanket_flags(r: dict | None) -> tuple:
    """(under-tests in grms, below the statistic somewhere in the band) of one margins row."""
    if r is None:
        return None, None
    grms = r.get("margin_grms_db", r.get("over_test_db", r.get("margin_db")))
    band = r.get("min_margin_to_mpe_db")
    below = _flag(band) if band is not None else (_truthy(r.get("undercovers", r.get("under_covers")))
                                                 if ("undercovers" in r or "under_covers" in r) else None)
    return _flag(grms), below


def _yes_no(v) -> str:
    return "" if v is None else ("yes" if v else "no")


def _is_self(r: dict) -> bool:
    """A margins row that compares the statistical spec with itself."""
    return str(r.get("kind", "")) == "statistical" or _plots.spec_label(r.get("spec", "")) in (
        "statistical qualification", "qualification")


class _Builder:
    def __init__(self, res: _plots.ResultsFolder, plot_dir: Path, quantities) -> None:
        self.res = res
        self.plot_dir = plot_dir
        self.quantities = tuple(quantities)
        self.blocks: list = []
        self.figures: list[_Figure] = []

    def add(self, *blocks):
        self.blocks.extend(blocks)

    def note(self, text):
        self.add(_Para(text, note=True))

    def figure(self, func, name: str, caption: str, *args, **kwargs):
        path = func(self.res, *args, self.plot_dir / f"{name}.png", **kwargs)
        if path is not None:
            fig = _Figure(Path(path), f"plots/{Path(path).name}", caption)
            self.figures.append(fig)
            self.add(fig)
        return path

    def frame(self, name, what: str):
        """A results table, or None with a note that it is absent."""
        f = self.res.frame(name)
        if f is None or f.empty:
            self.note(f"{name}.csv is absent: no {what}.")
            return None
        return f

    # -- sections ------------------------------------------------------------------------
    def header(self):
        m = self.res.manifest()
        name = str(m.get("study") or m.get("study_name") or (self.res.path.name if self.res.path else "study"))
        self.title = f"Random-vibration environment: {name}"
        self.add(_Heading(self.title, 1))
        description = m.get("description") or m.get("study_description")
        if description:
            self.add(_Para(str(description)))
        self.add(_Para("Coupled interface environment of the equipment units by the impedance/mobility method "
                       "with uncertainty quantification, built from the results folder "
                       f"{_folder_label(self.res.path, name)} by impmob_uq "
                       f"{m.get('package_version', m.get('version', ''))}."))

    def executive(self):
        self.add(_Heading("Executive summary"))
        rows = _plots._unit_rows(self.res)
        if not rows:
            self.note("summary.csv is absent: no executive summary.")
            return
        margins = self.res.frame("levels/margins")
        table, below_units = [], []
        for r in rows:
            grms_flag, band_flag = _blanket_flags(_margin_row(margins, r["unit"], r["blanket"]))
            if grms_flag is None and band_flag is None:  # an older folder: the summary's own columns
                s = self.res.frame("summary")
                sr = s[s["unit"].astype(str) == r["unit"]].iloc[0].to_dict()
                grms_flag = _flag(sr.get("overtest_db", sr.get("over_test_db")))
            if band_flag:
                below_units.append(f"{r['unit']} ({r['blanket']})")
            diff = (20 * math.log10(r["test_grms"] / r["blanket_grms"])
                    if _is_number(r["test_grms"]) and _is_number(r["blanket_grms"]) and r["blanket_grms"] > 0
                    else None)
            with_notched = any(x["notched_grms"] is not None for x in rows)
            row = [r["unit"], r["axis"], format_number(r["test_grms"])]
            row += [format_number(r["notched_grms"])] if with_notched else []
            row += [r["blanket"], format_number(r["blanket_grms"]), format_db(diff), _yes_no(grms_flag),
                    _yes_no(band_flag)]
            table.append(row)
        header = ["Unit", "Axis", "Test spec [grms]"] + (["Notched [grms]"] if with_notched else [])
        header += ["Blanket spec it replaces", "Blanket [grms]", "Test vs blanket [dB]", FLAG_GRMS, FLAG_BAND]
        s = self.res.frame("summary")
        stat = _one_value(s, "statistic") if s is not None else None
        caption = ("Per unit and axis: the test spec (statistical qualification) against the blanket spec it "
                   "replaces; the two flags are the blanket spec's")
        self.add(_Table(header, table, caption, [False, False, True] + [True] * with_notched
                        + [False, True, True, False, False]))
        if below_units:
            self.add(_Warning(f"{FLAG_BAND}: the blanket spec of {len(below_units)} of {len(rows)} units",
                              [", ".join(below_units)]))
        self.add(_Para("Test spec: the statistical qualification spec (acceptance + the qualification margin), "
                       "enveloping the statistic"
                       + (f" ({stat})" if stat else "") + "; notched: the same spec notched at the unit's "
                       "resonances to the force limit. Test vs blanket: 20 log10 of the grms ratio; negative = the "
                       "statistical test is lower than the blanket practice. " + _FLAG_TEXT))
        self.figure(_plots.plot_executive, "executive_summary",
                    "Per unit: the statistical test spec grms against the blanket spec it replaces.")

    def levels(self, units):
        self.levels_head()
        for unit in units:
            self.levels_unit(unit)
        self.levels_tail(units)

    def levels_head(self):
        self.add(_Heading("Test levels"))

    def levels_tail(self, units):
        if not any(self.res.level_specs(u) for u in units):
            self.note("No levels/<unit>_<kind>.csv files: no breakpoint tables.")
            for ch in self.res.channels(self.quantities):
                self.figure(_plots.plot_psd_bands, f"psd_{_safe(ch)}",
                            f"{ch}: percentile bands, P50 and nominal response.", ch)

    def levels_unit(self, unit):
        """One unit's level tables and figures (nothing when it has no level files)."""
        specs = self.res.level_specs(unit)
        if not specs:
            return
        self.add(_Heading(unit, 3))
        group = _Group()
        for kind, ls in specs.items():
            if kind.endswith("_notched"):
                continue
            force = kind.startswith("force")
            t = ls.table[[c for c in ("frequency_hz", "asd", "slope_db_oct") if c in ls.table]]
            asd_unit = "N²/Hz" if force else "g²/Hz"
            rms_word = "N rms" if force else "grms"
            tab = _table(t, {"frequency_hz": "Frequency [Hz]", "asd": f"ASD [{asd_unit}]",
                             "slope_db_oct": "Slope [dB/oct]"},
                         f"{unit} {ls.label}: overall {format_number(ls.grms)} {rms_word}")
            group.tables.append(tab)
        self.add(group)
        notes = [ls.comment for ls in specs.values() if ls.comment]
        if notes:
            self.note("; ".join(dict.fromkeys(notes)) + ".")
        self.figure(_plots.plot_levels, f"levels_{_safe(unit)}",
                    f"{unit}: the statistic the specs envelope, statistical acceptance/qualification specs, "
                    "blanket-factor specs and the P50-P95 band of the coupled interface acceleration.", unit)
        notched = specs.get("qualification_notched")
        if notched is not None:
            self.add(_notch_table(unit, notched, specs.get("qualification")))
        for ch in self.res.channels(("force",)):
            if ch.split("/")[0] == unit:
                self.figure(_plots.plot_psd_bands, f"psd_{_safe(ch)}",
                            f"{ch}: P50-P95 and P95-P99 bands over the Monte Carlo samples, P50, nominal "
                            "response and the force-limit spec.", ch)

    def envelope_price(self, units):
        """The levels side of issue 16: excess over the statistic, trade tables, load factors."""
        self.add(_Heading("Price of the envelope and design load factors"))
        exc = self.res.frame("levels/excess")
        if exc is None or exc.empty:
            self.note("levels/excess.csv is absent: no envelope excess table.")
        else:
            stat = _one_value(exc, "statistic")
            t = exc.drop(columns=["statistic"]) if stat is not None else exc
            t = t.drop(columns=[c for c in ("quantity",) if c in t and t["spec"].astype(str).str.contains(
                "force").eq(t[c].astype(str).eq("force")).all()])
            self.add(*_split_tables(t, "Excess of every spec over the statistic it envelopes", keys=("unit", "spec"),
                                    note=f"; statistic: {stat}" if stat else ""))
        trades = [u for u in units if self.res.frame(f"levels/trade_{u}") is not None]
        if not trades:
            self.note("levels/trade_<unit>.csv are absent: no trade tables (levels.trade_table = true writes them).")
        for u in trades:
            t = self.res.frame(f"levels/trade_{u}")
            self.add(*_split_tables(t, f"{u}: excess against breakpoint count and slope limit", keys=()))
            self._levels_plot("plot_trade", f"trade_{_safe(u)}",
                              f"{u}: envelope excess against breakpoint count and slope limit.", u)
        lf = self.res.frame("levels/load_factors")
        if lf is None or lf.empty:
            self.note("levels/load_factors.csv is absent: no design load factors.")
        else:
            stat = None
            if {"statistic_label", "quantity"} <= set(lf.columns):
                generic = [str(lab).replace(str(q), "<quantity>") for lab, q in zip(lf["statistic_label"], lf["quantity"])]
                stat = generic[0] if len(set(generic)) == 1 else None
            t = lf.drop(columns=[c for c in ("statistic_label",) if c in lf and stat is not None])
            self.add(*_split_tables(t, "Design load factors: 3-sigma equivalent accelerations and interface "
                                    "forces per unit", keys=("unit", "quantity"),
                                    note=f"; statistic: {stat}" if stat else ""))
            self._levels_plot("plot_load_factors", "load_factors",
                              "Design load factors per unit against the blanket practice.")

    def _levels_plot(self, name, file_name, caption, *args):
        """A figure of the levels helper module (impmob_uq.study.plots_levels), when it has it."""
        try:
            from impmob_uq.study import plots_levels
        except ImportError:
            return None
        func = getattr(plots_levels, name, None)
        return None if func is None else self.figure(func, file_name, caption, *args)

    def margins(self):
        self.add(_Heading("Margins against the blanket-factor practice"))
        m = self.res.frame("levels/margins")
        if m is None or m.empty:
            self.note("levels/margins.csv is absent: no margin table.")
        else:
            self.add(_Para(_FLAG_TEXT))
            rows = []
            for r in m.to_dict("records"):
                if _is_self(r):
                    continue  # the statistical spec against itself says nothing
                grms_flag, band_flag = _blanket_flags(r)
                spec_grms = r.get("grms_g", r.get("spec_grms"))
                ref = r.get("reference_common_grms_g", r.get("statistical_grms"))
                db = r.get("margin_grms_db", r.get("over_test_db"))
                rows.append([str(r.get("unit", "")), _plots.spec_label(r.get("spec", "")), format_number(spec_grms),
                             format_number(ref), format_db(db), format_db(r.get("min_margin_to_mpe_db")),
                             format_number(r.get("min_margin_to_mpe_frequency_hz")), _yes_no(grms_flag),
                             _yes_no(band_flag), format_number(r.get("p_exceed_rms", r.get("probability"))),
                             format_number(r.get("p_exceed_anywhere"))])
            header = ["Unit", "Spec", "Spec [grms]", "Qualification [grms]", "Spec vs qualification [dB]",
                      "Least margin to the statistic [dB]", "At [Hz]", FLAG_GRMS, FLAG_BAND,
                      "P(rms exceeds spec) [-]", "P(exceeded somewhere) [-]"]
            keep = [i for i in range(len(header)) if i < 2 or any(row[i] for row in rows)]
            numeric = [False, False, True, True, True, True, True, False, False, True, True]
            t = _Table([header[i] for i in keep], [[row[i] for i in keep] for row in rows],
                       "Every blanket and generic spec against the statistical specs (levels/margins.csv)",
                       [numeric[i] for i in keep])
            self.add(*_split_rows_table(t, keys=2))
        bands = self.res.frame("levels/margins_bands")
        if bands is not None and len(bands) and {"unit", "band_center_hz"} <= set(bands.columns):
            db = _plots._col(bands, "margin_to_mpe_db", "margin_db", "over_test_db")
            name = _plots._col(bands, "band_nominal_hz", "band_center_hz")
            rows = []
            keys = [c for c in ("unit", "spec") if c in bands]
            for key, g in bands.groupby(keys, sort=False):
                key = key if isinstance(key, tuple) else (key,)
                if len(key) > 1 and _is_self({"spec": key[1]}):
                    continue
                vals = pd.to_numeric(g[db], errors="coerce")
                neg = g[vals < 0]
                if not len(neg):
                    continue
                worst = neg.loc[pd.to_numeric(neg[db]).idxmin()]
                rows.append([str(key[0]), _plots.spec_label(key[1]) if len(key) > 1 else "",
                             f"{len(neg)} of {len(g)}",
                             ", ".join(_plots._band_label(float(b)) for b in neg[name]),
                             format_db(worst[db]), _plots._band_label(float(worst[name]))])
            what = "the statistic" if db == "margin_to_mpe_db" else "the statistical spec"
            if rows:
                self.add(_Table(["Unit", "Spec", "Bands below", "Bands [Hz]", "Worst [dB]", "Worst band [Hz]"],
                                rows, f"1/3-octave bands in which a spec's mean ASD is below {what} "
                                "(levels/margins_bands.csv)", [False, False, True, False, True, True]))
            else:
                self.add(_Para(f"No spec is below {what} in any 1/3-octave band (levels/margins_bands.csv)."))
        exc = self.res.frame("exceedance")
        if exc is not None and len(exc):
            what = _one_value(exc, "what")
            t = exc.drop(columns=["what"]) if what is not None else exc
            self.add(*_split_tables(t, "Probability that the coupled rms exceeds each spec (Clopper-Pearson "
                                    "interval)" + (f"; event: {what}" if what else ""), keys=("channel",)))

    def interface(self, units):
        self.interface_head()
        for u in units:
            self.interface_unit(u)
        self.interface_tail(units)

    def interface_head(self):
        self.add(_Heading("Coupled against bare-carrier interface environment"))

    def interface_unit(self, u):
        self.figure(_plots.plot_coupled_vs_bare, f"coupled_vs_bare_{_safe(u)}",
                    f"{u}: coupled interface acceleration PSD (unit mounted) over the bare-carrier "
                    "(hard-mounted, unit absent) PSD at the same point.", u)

    def interface_tail(self, units):
        if not any(_plots.coupled_vs_bare_channels(self.res, u) for u in units):
            self.note("No free_accel channels in psd_percentiles.csv / nominal_psd.csv: no coupled vs "
                      "bare-carrier overlay.")

    def load_paths(self):
        p = self.res.frame("path_contributions")
        if p is None or p.empty:
            return  # a study with one load path (no acoustic source)
        self.add(_Heading("Load paths: acoustic against mechanical (base) input"))
        acc = p[p["quantity"] == "accel"]
        cols = ["unit"] + [c for c in acc.columns if c.startswith(("rms_", "share_")) and c != "rms_unit"]
        self.add(*_split_tables(acc[cols], "Nominal interface acceleration rms [g] per load path and each "
                                "path's share of the mean square [-]; the paths are uncorrelated, so the "
                                "mean squares add (path_contributions.csv, every channel)", keys=("unit",)))

    def force_limits(self):
        fl = self.res.frame("levels/force_limits")
        if fl is None or fl.empty:
            return
        self.add(_Heading("Force limits"))
        cols = [c for c in ("unit", "total_mass_kg", "primary_frequency_hz", "c2_at_f0", "semi_empirical_c2",
                            "simple_two_dof_c2", "accel_spec_grms_g", "notched_grms_g", "force_limit_rms_n",
                            "max_notch_depth_db", "max_notch_frequency_hz") if c in fl]
        if len(cols) < 3:
            cols = list(fl.columns)
        self.add(*_split_tables(fl[cols], "Force limits per unit (every column in levels/force_limits.csv)"))

    def rms(self):
        self.add(_Heading("Rms statistics"))
        st = self.res.frame("rms_statistics")
        if st is None or st.empty:
            self.note("rms_statistics.csv is absent: no rms statistics.")
        else:
            q = st["quantity"].astype(str) if "quantity" in st else None
            if q is not None:
                st = st[q.isin(self.quantities)]
            cols = [c for c in st.columns if c not in ("unit", "quantity")]
            self.add(*_split_tables(st[cols], "Overall rms over the Monte Carlo samples, in each channel's rms unit",
                                    keys=("channel",)))
        lim = self.res.frame("statistical_limits")
        if lim is not None and len(lim):
            if "channel" in lim:
                lim = lim[lim["channel"].astype(str).map(channel_q).isin(self.quantities)]
            if {"kind", "beta", "gamma"} <= set(lim.columns):
                lim = lim.drop(columns=[c for c in ("label",) if c in lim])
            self.add(*_split_tables(lim, "Statistical limits (the limit columns above): method, coverage and "
                                    "confidence", keys=("channel",)))
        pc = self.res.frame("percentile_confidence")
        if pc is not None and len(pc):
            pc = pc.drop(columns=[c for c in ("label",) if c in pc])
            self.add(_table(pc, {"level": "Level", "beta": "beta [-]", "rank": "Rank r", "confidence": "Confidence [-]"},
                            "Confidence that the order statistic X_(r) bounds each percentile of the PSD bands"))
        self.note("Histograms of the rms of every channel: rms_histograms.csv (plots.plot_rms_histogram draws "
                  "them); left out of the report to keep it small.")

    def sobol(self, units):
        if self.sobol_head():
            for unit in units:
                self.sobol_unit(unit)
            self.sobol_tail(units)

    def _sobol_indices(self):
        """sobol_rms.csv when it has indices (``ST``), else None."""
        s = self.res.frame("sobol_rms")
        return s if s is not None and not s.empty and "ST" in s else None

    def sobol_head(self) -> bool:
        """The section's heading and note; False when there are no indices (nothing else follows)."""
        self.add(_Heading("Sensitivity: Sobol' indices"))
        s = self.res.frame("sobol_rms")
        if s is None or s.empty:
            self.note("sobol_rms.csv is absent: no Sobol' ranking.")
            return False
        if "ST" not in s:
            self.note(" ".join(map(str, s.iloc[:, 0])))
            return False
        manifest = self.res.manifest()
        intervals = [n for n in manifest.get("notes", []) if str(n).startswith("Sobol' intervals")]
        design = manifest.get("designs", {}).get("sobol", {})
        streamed = ""
        if design.get("streamed"):
            streamed = (f" The design was streamed ({design.get('blocks_per_chunk')} base blocks per chunk): the "
                        f"indices come from sums accumulated chunk by chunk; {', '.join(design.get('not_written', []))} "
                        "are not written.")
        self.add(_Para((intervals[0] + " " if intervals else "")
                       + "S1: first-order index, ST: total index; ± the half-width of the confidence interval."
                       + streamed))
        return True

    def sobol_unit(self, unit):
        """One unit's ranking tables and figures (nothing without indices or channels of the unit)."""
        s = self._sobol_indices()
        if s is None:
            return
        out_col = _plots._col(s, "channel", "output")
        chans = [c for c in dict.fromkeys(s[out_col].astype(str))
                 if c.split("/")[0] == unit and channel_q(c) in self.quantities]
        if not chans:
            return
        self.add(_Heading(unit, 3))
        for ch in chans:
            rows = s[s[out_col].astype(str) == ch].sort_values("ST", ascending=False, kind="stable")
            table = []
            for i, r in enumerate(rows.head(_TOP_SOBOL).to_dict("records"), 1):
                flags = [f for f, col in (("CI includes 0", "ci_includes_zero"), ("negative S1", "negative_S1"))
                         if _truthy(r.get(col))]
                table.append([str(int(r["rank"])) if _is_number(r.get("rank")) else str(i), str(r["parameter"]),
                              _pm(r.get("S1"), r.get("S1_conf")), _pm(r.get("ST"), r.get("ST_conf")),
                              ", ".join(flags)])
            self.add(_Table(["Rank", "Parameter", "S1 ± conf [-]", "ST ± conf [-]", "Flags"], table,
                            f"{ch} rms: top {len(table)} of {len(rows)} parameters by ST"))
            if channel_q(ch) == "accel":
                self.figure(_plots.plot_sobol_bars, f"sobol_{_safe(ch)}",
                            f"{ch} rms: first-order and total Sobol' indices with confidence intervals.", ch)
                self.figure(_plots.plot_sobol_map, f"sobol_map_{_safe(ch)}",
                            f"{ch}: total Sobol' index per 1/3-octave band and parameter.", ch)

    def sobol_tail(self, units):
        """Convergence table and figure, notes on absent files (nothing without indices)."""
        if self._sobol_indices() is None:
            return
        self._convergence_table(units)
        if self.res.frame("sobol_bands") is None:
            self.note("sobol_bands.csv is absent: no frequency-by-parameter maps.")
        if self.res.frame("sobol_convergence") is None:
            self.note("sobol_convergence.csv is absent: no convergence plots.")

    def _convergence_table(self, units, top=3):
        """Per unit: the widest ST half-width among its ``top`` parameters at each N (the
        adaptive design's criterion), from sobol_convergence.csv; one figure for the first unit."""
        c = self.res.frame("sobol_convergence")
        if c is None or c.empty or not {"channel", "n_base", "parameter", "ST_conf"} <= set(c.columns):
            return
        ns = sorted(pd.unique(c["n_base"]))
        rows, first = [], None
        for unit in units:
            ch = next((x for x in dict.fromkeys(c["channel"].astype(str))
                       if x.split("/")[0] == unit and channel_q(x) == "accel"), None)
            if ch is None:
                continue
            first = first or ch
            g = c[c["channel"].astype(str) == ch]
            last = g[g["n_base"] == max(ns)].sort_values("ST", ascending=False, kind="stable")
            top_p = set(last["parameter"].astype(str).head(top))
            sel = g[g["parameter"].astype(str).isin(top_p)]
            rows.append([ch] + [format_number(sel[sel["n_base"] == n]["ST_conf"].max()) for n in ns])
        if rows:
            self.add(_Table(["Channel"] + [f"N = {int(n)}" for n in ns], rows,
                            f"Convergence: widest ST half-width among the top {top} parameters against the base "
                            "sample size N (sobol_convergence.csv)", [False] + [True] * len(ns)))
        if first is not None:
            self.figure(_plots.plot_sobol_convergence, f"convergence_{_safe(first)}",
                        f"{first} rms: total Sobol' indices against the base sample size N (band: confidence "
                        "interval); the other units are in the table above.", first)

    def morris(self):
        self.add(_Heading("Screening: Morris elementary effects"))
        m = self.res.frame("morris")
        if m is None or m.empty:
            self.note("morris.csv is absent: no Morris screening.")
            return
        for out in dict.fromkeys(m["output"].astype(str)):
            rows = m[m["output"].astype(str) == out]
            rows = rows.sort_values("rank" if "rank" in rows else "mu_star", ascending="rank" in rows, kind="stable")
            cols = [c for c in ("rank", "parameter", "mu_star", "mu_star_conf", "mu", "sigma") if c in rows]
            self.add(_table(rows[cols].head(_TOP_SOBOL), {c: _label(c) for c in cols}, f"{out} rms: Morris screening"))
            if channel_q(out) == "accel":
                self.figure(_plots.plot_morris, f"morris_{_safe(out)}",
                            f"{out} rms: Morris mu* against sigma; points above sigma = mu* are dominated by "
                            "interactions or non-linearity.", out)

    def provenance(self):
        self.add(_Heading("Provenance of the inputs"))
        p = self.res.frame("provenance")
        if p is None or p.empty:
            self.note("provenance.csv is absent: no provenance table.")
            return
        self.add(*_split_tables(p, "Where every input comes from (provenance.csv)", keys=()))

    def failures(self):
        self.add(_Heading("Failed samples"))
        f = self.res.frame("failures")
        if f is None:
            self.note("failures.csv is absent.")
        elif f.empty:
            self.add(_Para("No failed samples."))
        else:
            self.add(_Warning(f"{len(f)} sample(s) failed and were left out of the statistics"))
            self.add(*_split_tables(f.head(50), "Failed samples" + (" (first 50)" if len(f) > 50 else ""),
                                    keys=("design", "sample")))

    def summary(self):
        self.add(_Heading("Per-unit summary"))
        s = self.res.frame("summary")
        if s is None or s.empty:
            self.note("summary.csv is absent: no closing summary table.")
            return
        stat = _one_value(s, "statistic")
        t = s.drop(columns=[c for c in ("statistic", "channel") if c in s and (c != "statistic" or stat is not None)])
        self.add(*_split_tables(t, "Per unit: coupled rms and the levels derived from it",
                                note=f"; statistic: {stat}" if stat else ""))
        self.add(_Para("Nominal: deterministic coupled response. P95: 95th percentile of the Monte Carlo rms. "
                       "Statistic (MPE): the maximum expected level. Blanket vs qualification: 20 log10 of the grms "
                       f"ratio; negative = the blanket practice under-tests in grms. {FLAG_BAND}: see the margins."))

    def manifest(self):
        self.add(_Heading("Study and run"))
        m = self.res.manifest()
        facts = []
        for key, label in (("package_version", "impmob_uq version"), ("version", "impmob_uq version"),
                           ("study", "Study"), ("study_file", "Study file (copy)"),
                           ("study_sha256", "Study file SHA-256"), ("seed", "Seed"), ("backend", "Backend"),
                           ("n_jobs", "Workers (n_jobs)"), ("failures", "Failed samples")):
            if key in m:
                facts.append((label, str(m[key])))
        if facts:
            self.add(_Table(["Item", "Value"], facts, "Manifest (timings and host: run_info.json)"))
        designs = m.get("designs")
        if isinstance(designs, dict) and designs:
            rows = [[d, str(v.get("method", "")), format_number(v.get("n")), format_number(v.get("rows")),
                     format_number(v.get("replicates", 1)), format_number(v.get("rows_all_replicates", v.get("rows"))),
                     format_number(v.get("failures", "")), str(v.get("fingerprint", ""))[:16]]
                    for d, v in designs.items() if isinstance(v, dict)]
            self.add(_Table(["Design", "Method", "N", "Rows", "Replicates", "Model runs", "Failures",
                             "Fingerprint"], rows, "Sample designs"))
        notes = m.get("notes")
        if notes:
            self.add(_Para("Notes: " + " ".join(str(n) if str(n).endswith(".") else f"{n}." for n in notes)))
        if not m:
            self.note("manifest.json is empty: no run facts.")
        params = self.res.frame("parameters")
        if params is not None and len(params):
            self.add(*_split_tables(params, "Uncertain parameters", keys=("name",)))


def _notch_table(unit, notched, unnotched) -> "_Table":
    """One row per notch of the notched qualification spec (contiguous breakpoints notched by more
    than 0.05 dB): where it starts and ends, where it is deepest and how deep."""
    t = notched.table
    f = pd.to_numeric(t["frequency_hz"], errors="coerce").to_numpy(float)
    depth = pd.to_numeric(t["notch_depth_db"], errors="coerce").to_numpy(float) if "notch_depth_db" in t \
        else np.zeros(len(t))
    inside = np.nan_to_num(depth) > 0.05
    rows, i = [], 0
    while i < len(t):
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < len(t) and inside[j + 1]:
            j += 1
        k = i + int(np.nanargmax(depth[i:j + 1]))
        rows.append([format_number(f[i]), format_number(f[j]), format_number(f[k]), format_db(-depth[k]),
                     str(j - i + 1)])
        i = j + 1
    cap = (f"{unit} qualification notched: {format_number(notched.grms)} grms"
           + (f" (unnotched {format_number(unnotched.grms)} grms)" if unnotched is not None else "")
           + f"; {len(rows)} notch(es), every breakpoint in levels/{unit}_qualification_notched.csv")
    return _Table(["From [Hz]", "To [Hz]", "Deepest at [Hz]", "Depth [dB]", "Breakpoints [-]"], rows, cap,
                  [True] * 5)


def _split_rows_table(t: _Table, keys: int = 1, max_columns: int = _MAX_COLUMNS) -> list:
    """A ready table split by columns (the first ``keys`` repeated) when it is too wide."""
    n = len(t.header)
    if n <= max_columns:
        return [t]
    width = max_columns - keys
    out = []
    parts = [list(range(i, min(i + width, n))) for i in range(keys, n, width)]
    for j, cols in enumerate(parts):
        idx = list(range(keys)) + cols
        out.append(_Table([t.header[i] for i in idx], [[r[i] for i in idx] for r in t.rows],
                          f"{t.caption} ({j + 1} of {len(parts)})",
                          None if t.numeric is None else [t.numeric[i] for i in idx]))
    return out


def channel_q(channel: str) -> str:
    return _plots.channel_quantity(channel)


def _truthy(v) -> bool:
    if isinstance(v, str):
        return v.strip().lower() in ("true", "1", "yes")
    try:
        return bool(v) and not (isinstance(v, float) and math.isnan(v))
    except (TypeError, ValueError):
        return False


def _pm(value, conf) -> str:
    if not _is_number(value):
        return ""
    return f"{format_number(value)} ± {format_number(conf)}" if _is_number(conf) else format_number(value)


def _safe(name: str) -> str:
    return "".join(ch if ch.isalnum() or ch in "-." else "_" for ch in str(name))


# --------------------------------------------------------------------------------------------
# the PDF
# --------------------------------------------------------------------------------------------
_CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable", "chrome")
_CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
                   "--disable-extensions", "--disable-sync", "--no-default-browser-check", "--disable-dev-shm-usage",
                   "--disable-component-update", "--mute-audio", "--no-pdf-header-footer")


def find_chromium() -> str | None:
    """The Chromium (or Chrome) executable on the PATH, or None."""
    for name in _CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def html_to_pdf(html_path, pdf_path, *, chromium: str | None = None, timeout: float = 300.0) -> Path | None:
    """Print an HTML file to PDF with headless Chromium (A4, the report's print CSS).

    The creation and modification dates Chromium stamps into the PDF are replaced by zeros of the
    same length (offsets unchanged), so the same HTML gives the same PDF bytes.

    Parameters
    ----------
    html_path, pdf_path : path-like
    chromium : str, optional
        Executable; default :func:`find_chromium`.
    timeout : float
        Seconds before Chromium is given up [s].

    Returns
    -------
    pathlib.Path or None
        The PDF, or None when no Chromium is installed (Debian: ``apt-get install chromium``).

    Raises
    ------
    RuntimeError
        Chromium ran but wrote no PDF (its last output lines in the message).
    """
    exe = chromium or find_chromium()
    if exe is None:
        return None
    html_path, pdf_path = Path(html_path).resolve(), Path(pdf_path).resolve()
    with tempfile.TemporaryDirectory(prefix=".chromium-") as profile:
        cmd = [exe, *_CHROMIUM_FLAGS, f"--user-data-dir={profile}", f"--print-to-pdf={pdf_path}",
               html_path.as_uri()]
        proc = subprocess.run(cmd, stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=timeout)
    if not pdf_path.is_file() or pdf_path.stat().st_size == 0:
        tail = "\n".join((proc.stderr or proc.stdout or "").strip().splitlines()[-5:])
        raise RuntimeError(f"chromium {exe!r} wrote no PDF (exit {proc.returncode}): {tail}")
    data = pdf_path.read_bytes()
    scrubbed = re.sub(rb"/(CreationDate|ModDate) \(D:[^)]*\)", lambda m: re.sub(rb"[0-9]", b"0", m.group(0)), data)
    if scrubbed != data:
        pdf_path.write_bytes(scrubbed)
    return pdf_path


# --------------------------------------------------------------------------------------------
# the build
# --------------------------------------------------------------------------------------------
#: the report's sections in order (``_Builder`` methods); those taking the unit list
SECTIONS = ("header", "executive", "levels", "envelope_price", "margins", "interface", "load_paths", "force_limits",
            "rms", "sobol", "morris", "provenance", "failures", "summary", "manifest")
_UNIT_SECTIONS = frozenset({"levels", "envelope_price", "interface", "sobol"})


def _sections(res, plot_dir: Path, quantities, tasks, units):
    """Build the report parts ``tasks`` (``(method, *args)`` of :class:`_Builder`, or a section
    name): (blocks, figures, title or None)."""
    if isinstance(res, (str, os.PathLike)):  # in a worker process: read the folder there
        res = _plots.ResultsFolder(Path(res))
    b = _Builder(res, plot_dir, quantities)
    for task in tasks:
        if isinstance(task, str):
            getattr(b, task)(units) if task in _UNIT_SECTIONS else getattr(b, task)()
        else:
            getattr(b, task[0])(*task[1:])
    return b.blocks, b.figures, getattr(b, "title", None)


def _tasks(units) -> list:
    """The sections as tasks, the long ones split per unit (same blocks in the same order)."""
    out = []
    for name in SECTIONS:
        if name in ("levels", "interface", "sobol"):
            out += [(f"{name}_head",)] + [(f"{name}_unit", u) for u in units] + [(f"{name}_tail", units)]
        else:
            out.append(name)
    return out


def _build_sections(res, plot_dir: Path, quantities, units, n_jobs: int):
    """Every section in order; with ``n_jobs`` > 1 and a report of a folder on disk, sections are
    drawn in worker processes, one task per section (the figures are the same files: each
    section is a pure function of the folder)."""
    if n_jobs > 1 and res.path is not None and not res._frames:
        from joblib import Parallel, delayed

        parts = Parallel(n_jobs=n_jobs, backend="loky")(
            delayed(_sections)(str(res.path), plot_dir, quantities, (task,), units) for task in _tasks(units))
    else:
        parts = [_sections(res, plot_dir, quantities, SECTIONS, units)]
    blocks = [blk for p in parts for blk in p[0]]
    figures = [fig for p in parts for fig in p[1]]
    title = next(p[2] for p in parts if p[2] is not None)
    return blocks, figures, title


def build_report(results, out_dir=None, *, quantities=DEFAULT_QUANTITIES, quiet: bool = True,
                 pdf: bool = False, n_jobs: int = 1, while_printing=None) -> tuple[Path, Path]:
    """Make the figures, ``report.md`` and the self-contained ``report.html`` of a study result.

    Parameters
    ----------
    results : path-like, StudyResult or ResultsFolder
        A results folder (``docs/results_folder.md``; ``manifest.json`` is required, every other
        file is optional and its section is replaced by a note), or a result still in memory.
    out_dir : path-like, optional
        Where the report and ``plots/`` go; default the results folder itself (required for a
        result in memory).
    quantities : iterable of str
        Channel quantities that get per-channel figures (PSD bands, histograms, Sobol' bars,
        convergence, Morris); default acceleration and force.
    quiet : bool
        No progress line for the figures.
    pdf : bool
        Also print ``report.pdf`` from the HTML with headless Chromium (:func:`html_to_pdf`,
        several seconds); skipped with a note on stderr when Chromium is not installed. The
        results writer and the CLI ask for it; the default is off.
    n_jobs : int
        Draw the sections' figures in this many worker processes (a folder on disk only); the
        files are the same with any value.
    while_printing : callable, optional
        The caller's own work (no arguments), run in a thread while Chromium prints the PDF (a
        process of its own, which leaves a core idle), or after the documents without a PDF;
        run exactly once, its exception raised here. The results writer formats the sample
        designs there: the report does not read them.

    Returns
    -------
    html_path, md_path : pathlib.Path
        ``<out_dir>/report.html`` and ``<out_dir>/report.md``; the figures are in
        ``<out_dir>/plots/``, the PDF (when made) is ``<out_dir>/report.pdf``.

    Raises
    ------
    InputError
        If the folder does not exist, has no ``manifest.json`` or holds a file that does not read.
    """
    if isinstance(results, (str, os.PathLike)):
        root = Path(results)
        if not root.is_dir():
            raise InputError(f"results folder {str(root)!r} does not exist or is not a folder")
        if not (root / "manifest.json").is_file():
            raise InputError(f"results folder {str(root)!r} has no manifest.json; expected a folder written by "
                             "'impmob-uq run' (docs/results_folder.md)")
        res = _plots.ResultsFolder(root)
        if res.manifest().get("kind") == "uq-load-cases":  # a study with load cases: the axes side by side
            from .report_load_cases import build_load_cases_report

            paths = build_load_cases_report(root, quiet=quiet)
            if while_printing is not None:
                while_printing()
            return paths[-1], paths[-2]
    else:
        res = _plots.as_results(results)
        root = res.path
    if out_dir is not None:
        root = Path(out_dir)
        root.mkdir(parents=True, exist_ok=True)
    if root is None:
        raise InputError("build_report: a result in memory needs out_dir (the folder for report and plots)")
    tmp = Path(tempfile.mkdtemp(prefix=".report-", dir=root))
    from ..progress import phase

    try:
        plot_dir = tmp / "plots"
        plot_dir.mkdir()
        units = res.units()
        with phase("report: figures and documents", enabled=not quiet):
            blocks, figures, title = _build_sections(res, plot_dir, quantities, units, n_jobs)
            (tmp / "report.md").write_text(_render_md(blocks), encoding="utf-8", newline="\n")
            (tmp / "report.html").write_text(_render_html(title, blocks), encoding="utf-8", newline="\n")
        made_pdf = None
        if pdf:
            with phase("report: PDF (headless Chromium)", enabled=not quiet), ThreadPoolExecutor(1) as pool:
                side = pool.submit(while_printing) if while_printing is not None else None
                made_pdf = html_to_pdf(tmp / "report.html", tmp / "report.pdf")
                if side is not None:
                    side.result()
            if made_pdf is None:
                print("note: report.pdf not made: no Chromium on the PATH (Debian: apt-get install chromium)",
                      file=sys.stderr)
        elif while_printing is not None:
            while_printing()
        # everything exists: move into place, the two documents last
        final_plots = root / "plots"
        final_plots.mkdir(exist_ok=True)
        for fig in figures:
            os.replace(fig.path, final_plots / fig.path.name)
        md_path, html_path = root / "report.md", root / "report.html"
        if made_pdf is not None:
            os.replace(made_pdf, root / "report.pdf")
        os.replace(tmp / "report.md", md_path)
        os.replace(tmp / "report.html", html_path)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return html_path, md_path
