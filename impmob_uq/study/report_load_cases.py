"""The report of a study with load cases: the test axes side by side.

Reads the study folder written by :func:`impmob_uq.io.results.write_results` for a
:class:`~impmob_uq.study.load_cases.LoadCasesResult` (one complete results folder per case, each
with its own report) and writes ``report.md`` / ``report.html`` beside them: the inputs per axis,
one table per quantity with the axes as columns (nominal, P95 and qualification grms, over-test
of the blanket spec), and per unit one figure with a panel per axis (coupled P50-P95 band, the
axis's input and its qualification spec).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from ..io.results import read_results
from .plots import DPI, _draw_band, _loglog, _positive, _save
from .report import _Figure, _Heading, _Para, _render_html, _render_md, _Table, format_db, format_number

__all__ = ["build_load_cases_report", "plot_unit_axes", "axes_table"]

#: summary columns set side by side, with their label and unit
AXES_QUANTITIES = (
    ("nominal_grms", "nominal coupled interface acceleration [g rms]"),
    ("P95_grms", "P95 coupled interface acceleration [g rms]"),
    ("qualification_grms", "qualification level [g rms]"),
    ("overtest_db", "over-test of the blanket spec against the qualification level [dB]"),
)


def axes_table(summary: pd.DataFrame, column: str) -> pd.DataFrame:
    """Units as rows, load cases as columns, for one summary column (file order kept)."""
    cases = list(dict.fromkeys(summary["load_case"]))
    units = list(dict.fromkeys(summary["unit"]))
    wide = summary.pivot_table(index="unit", columns="load_case", values=column, aggfunc="first", sort=False)
    return wide.reindex(index=units, columns=cases)


def plot_unit_axes(case_folders: dict, unit: str, out_path) -> Path | None:
    """One panel per load case: the unit's coupled interface acceleration band (P50-P95), the
    case's input and its qualification spec [g^2/Hz]; shared y axis. None if no case has the unit."""
    panels = []
    for case, res in case_folders.items():
        pct = res.frame("psd_percentiles")
        if pct is None:
            continue
        chans = [c for c in dict.fromkeys(pct["channel"].astype(str)) if c.startswith(f"{unit}/accel/")]
        if not chans:
            continue
        panels.append((case, res, chans))
    if not panels:
        return None
    n_dof = max(len(c) for _, _, c in panels)
    fig = Figure(figsize=(3.4 * len(panels) + 0.6, 3.2 * n_dof), dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(n_dof, len(panels), sharex=True, sharey=True, squeeze=False)
    values = []
    for j, (case, res, chans) in enumerate(panels):
        pct = res.frame("psd_percentiles")
        specs = res.level_specs(unit)
        inp = res.input_spec()
        for i in range(n_dof):
            ax = axes[i, j]
            if i >= len(chans):
                ax.set_axis_off()
                continue
            rows = pct[pct["channel"].astype(str) == chans[i]]
            f = _draw_band(ax, rows, full=False)
            _loglog(ax, f)
            values += [rows["P50"].to_numpy(float), rows["P95"].to_numpy(float)]
            if inp is not None:
                ax.plot(inp.frequency_hz, inp.asd, color="0.35", linestyle=":", linewidth=1.4, label="input")
            q = specs.get("qualification")
            if q is not None and i == 0:
                ax.plot(q.spec.frequency_hz, q.spec.asd, color="tab:red", linewidth=1.8, label="qualification")
            ax.set_title(f"load case {case}: {chans[i].split('/')[-1]}", fontsize=9)
            if j == 0:
                ax.set_ylabel("ASD [g$^2$/Hz]")
    vals = np.concatenate([np.ravel(_positive(v)) for v in values])
    vals = vals[np.isfinite(vals) & (vals > 0)]
    if vals.size:
        axes[0, 0].set_ylim(max(vals.min(), vals.max() * 1e-8) / 2, vals.max() * 3)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8, frameon=False)
    return _save(fig, out_path)


def build_load_cases_report(folder, *, quiet: bool = True) -> list[Path]:
    """Write ``report.md``, ``report.html`` and ``plots/<unit>_axes.png`` in the study ``folder``."""
    folder = Path(folder)
    manifest = json.loads((folder / "manifest.json").read_text(encoding="utf-8"))
    cases = manifest["load_cases"]
    summary = pd.read_csv(folder / "load_cases_summary.csv", comment="#")
    case_folders = {c["name"]: read_results(folder / c["folder"]) for c in cases}
    title = f"{manifest['study']}: load cases side by side"
    blocks = [_Heading(title, 1), _Para(manifest.get("description", "")),
              _Para("Each load case is the study run with that case's base input only, on the same samples "
                    "(same seed and designs); each has its full report in its folder. Tables: units as rows, "
                    "the axes as columns.", note=True)]
    blocks.append(_Heading("Inputs"))
    blocks.append(_Table(["load case", "direction", "input [g rms]", "folder"],
                         [[c["name"], c["direction"], format_number(c["input_grms"]), f"{c['folder']}/report.html"]
                          for c in cases], "Base input per load case"))
    blocks.append(_Heading("Levels per axis"))
    for column, label in AXES_QUANTITIES:
        if column not in summary:
            continue
        wide = axes_table(summary, column)
        fmt = format_db if column.endswith("_db") else format_number
        blocks.append(_Table(["unit"] + list(wide.columns),
                             [[u] + [fmt(v) for v in row] for u, row in zip(wide.index, wide.to_numpy())],
                             label))
    blocks.append(_Heading("Interface spectra per axis"))
    written = []
    for unit in dict.fromkeys(summary["unit"]):
        rel = f"plots/{unit}_axes.png"
        path = plot_unit_axes(case_folders, unit, folder / rel)
        if path is not None:
            written.append(path)
            blocks.append(_Figure(path, rel, f"{unit}: coupled interface acceleration per load case (P50-P95 "
                                  "band), the case's input and the unit's qualification level"))
    (folder / "report.md").write_text(_render_md(blocks), encoding="utf-8", newline="\n")
    (folder / "report.html").write_text(_render_html(title, blocks), encoding="utf-8", newline="\n")
    if not quiet:
        print(f"report: {folder / 'report.html'}")
    return written + [folder / "report.md", folder / "report.html"]
