"""Plots and report built from a results folder on disk (tests/data/results_fixture)."""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.image import imread

from impmob_uq.errors import InputError
from impmob_uq.study import plots, report
from impmob_uq.study.report import build_report, format_db, format_number

FIXTURE = Path(__file__).parent / "data" / "results_fixture"
try:  # the levels figures (trade table, load factors) of impmob_uq.study.plots_levels
    from impmob_uq.study import plots_levels  # noqa: F401

    N_LEVELS_FIGURES = 2
except ImportError:
    N_LEVELS_FIGURES = 0


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    folder = tmp_path_factory.mktemp("results") / "fixture"
    shutil.copytree(FIXTURE, folder)
    html_path, md_path = build_report(folder)
    return folder, html_path, md_path


@pytest.fixture
def folder(tmp_path):
    out = tmp_path / "fixture"
    shutil.copytree(FIXTURE, out)
    return out


def _png_shape(path):
    img = imread(path)
    return img.shape[1], img.shape[0]


def _data_ink(path) -> float:
    """Fraction of the pixels of the figure's inner region that are coloured (not grey).

    Axes frames, ticks, labels and grid lines are black or grey; the plotted data (lines, bars,
    bands, markers) use matplotlib's colour cycle. A figure with empty axes has ~0 coloured ink.
    """
    img = imread(path)[..., :3]
    h, w = img.shape[:2]
    inner = img[h // 10: 9 * h // 10, w // 10: 9 * w // 10]
    chroma = inner.max(axis=-1) - inner.min(axis=-1)
    return float((chroma > 0.15).mean())


# ------------------------------------------------------------------------------- formatting
@pytest.mark.parametrize("value, text", [
    (14.13, "14.1"), (0.16, "0.160"), (151.316, "151"), (1234.5, "1230"), (9.996, "10.0"),
    (9.14e-5, "9.14e-05"), (0.0, "0"), (np.nan, ""), (True, "yes"), (64, "64"), ("BOX-A", "BOX-A"),
])
def test_format_number(value, text):
    assert format_number(value) == text


@pytest.mark.parametrize("value, text", [(1.81714, "+1.8"), (-8.16635, "-8.2"), (-0.01, "0.0"), (25, "+25.0")])
def test_format_db(value, text):
    assert format_db(value) == text


# ------------------------------------------------------------------------------- report
def _md_tables(md: str) -> list[list[str]]:
    """Every Markdown table as its lines."""
    out, cur = [], []
    for line in md.splitlines():
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            out.append(cur)
            cur = []
    return out + ([cur] if cur else [])


def _md_row(md: str, first: str) -> list[str]:
    line = next(line for line in md.splitlines() if line.startswith(f"| {first} |"))
    return [c.strip() for c in line.strip("|").split("|")]


@pytest.mark.slow
def test_executive_summary_first_with_both_flags(built):
    folder, html_path, md_path = built
    assert html_path == folder / "report.html" and md_path == folder / "report.md"
    md = md_path.read_text(encoding="utf-8")
    headings = re.findall(r"^## (.+)$", md, flags=re.M)
    assert headings[0] == "Executive summary" and headings[-1] == "Study and run"
    # fixture (make_results_fixture.py): BOX-A qualification 151.318 grms, notched 117, blanket +3 dB
    # 186.536 grms -> test vs blanket 20 log10(151.318/186.536) = -1.8 dB; the blanket is not below
    # the qualification in grms, but 1.36 dB below the statistic (the P95 PSD) at 358 Hz.
    # BOX-B: 143.262 against 55.9504 grms -> +8.2 dB, under-tests in grms and below the statistic.
    header = _md_tables(md)[0][0]
    assert "| Under-tests in grms | Below the statistic somewhere in the band |" in header
    assert _md_row(md, "BOX-A")[:9] == ["BOX-A", "z", "151", "117", "blanket +3 dB", "187", "-1.8", "no", "yes"]
    assert _md_row(md, "BOX-B")[:9] == ["BOX-B", "z", "143", "112", "blanket +3 dB", "56.0", "+8.2", "yes", "yes"]
    # the headline names its flag
    assert "WARNING: Below the statistic somewhere in the band: the blanket spec of 2 of 2 units" in md
    assert "![Per unit: the statistical test spec grms" in md.split("## Test levels")[0]


@pytest.mark.slow
def test_no_self_comparison_and_no_stale_numbers(built):
    _, _, md_path = built
    md = md_path.read_text(encoding="utf-8")
    margins = md.split("## Margins against the blanket-factor practice")[1].split("\n## ")[0]
    # margins.csv has a "statistical qualification" row (the spec against itself): left out
    assert "statistical qualification |" not in margins
    assert not re.search(r"\bnan\b", md) and "0 of 21 bands" not in md
    # band table: BOX-A blanket +6 dB is nowhere below the statistic in the bands -> no row;
    # every row's numbers are its own (worst value is negative, within the listed bands)
    for line in margins.splitlines():
        if line.startswith("| BOX-") and " of " in line:
            cells = [c.strip() for c in line.strip("|").split("|")]
            assert float(cells[4]) < 0 and cells[5] in cells[3].split(", ")
    assert "| BOX-A | blanket +6 dB | 0 of" not in margins


@pytest.mark.slow
def test_tables_fit_a_page_and_headers_have_one_style(built):
    _, _, md_path = built
    md = md_path.read_text(encoding="utf-8")
    for table in _md_tables(md):
        header = [c.strip() for c in table[0].strip("|").split("|")]
        assert len(header) <= 9, header  # wide tables are split, the key columns repeated
        for h in header:
            # "Name [unit]", never raw column names or units in parentheses
            assert "_" not in h and not re.search(r"\((?:grms|Hz|dB|g|N|kg|-|rms)\)", h), h
        body = "\n".join(table[2:])
        # the long statistic strings are in captions, not repeated in rows
        assert "sample P95 of the acceleration PSD" not in body
        assert "normal tolerance limit P95/50 on log10 squared" not in body
    assert md.count("statistic: normal tolerance limit P95/50 on log10 squared <quantity>, n=64") == 1


@pytest.mark.slow
def test_report_self_contained_and_small(built):
    folder, html_path, _ = built
    html = html_path.read_text(encoding="utf-8")
    n_png = len(list((folder / "plots").glob("*.png")))
    images = re.findall(r'<img src="([^"]+)"', html)
    # executive 1 + per unit (levels, force PSD, coupled vs bare, Sobol bars, Sobol map) 2 x 5 +
    # one convergence + 2 Morris = 14, + BOX-A's trade table and the load factors (plots_levels)
    assert len(images) == n_png == 14 + N_LEVELS_FIGURES
    assert all(src.startswith("data:image/png;base64,") for src in images)
    assert not re.search(r'(?:src|href)="(?:https?:|file:|/|plots/)', html)
    assert "<link" not in html and "<script" not in html
    assert html_path.stat().st_size < 700_000  # measured 410 kB; the main study's stays under 2 MB
    from PIL import Image
    for png in (folder / "plots").glob("*.png"):
        with Image.open(png) as im:
            assert im.mode == "P" and "Software" not in im.info, png.name  # palette, no metadata


@pytest.mark.slow
def test_markdown_links_exist(built):
    folder, _, md_path = built
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md_path.read_text(encoding="utf-8"))
    assert len(links) == 14 + N_LEVELS_FIGURES
    for link in links:
        assert (folder / link).is_file(), link
    assert not list(folder.glob(".report-*"))  # temporary build folder removed


@pytest.mark.slow
def test_sections_and_tables(built):
    _, html_path, md_path = built
    html = html_path.read_text(encoding="utf-8")
    md = md_path.read_text(encoding="utf-8")
    for heading in ("Executive summary", "Test levels", "Price of the envelope and design load factors",
                    "Margins against the blanket-factor practice",
                    "Coupled against bare-carrier interface environment", "Force limits", "Rms statistics",
                    "Sensitivity: Sobol&#x27; indices", "Screening: Morris elementary effects",
                    "Provenance of the inputs", "Failed samples", "Per-unit summary", "Study and run"):
        assert f">{heading}</h2>" in html
    assert "P95/50 normal" in html and "P95/95 distribution-free" in html  # limit labels from the files
    assert "No failed samples." in html
    assert "0.700 ± 0.0920" in html  # BOX-A.f1 S1 with its interval
    assert "CI includes 0" in html
    assert "randomized-QMC" in md  # the interval kind, from the manifest notes
    assert "GSFC-STD-7000" in md  # provenance.csv
    assert "BOX-A: excess against breakpoint count and slope limit" in md  # levels/trade_BOX-A.csv
    assert "levels/trade_<unit>.csv are absent" not in md
    assert "BOX-A qualification notched: 117 grms (unnotched 151 grms); 1 notch(es)" in md
    # the fixture's notch: 10 dB Gaussian in ln f (sigma 0.08) at the 310 Hz resonance; deeper than
    # 0.05 dB for |ln(f/310)| < 0.26, i.e. the grid points 247-393 Hz, deepest at 311 Hz (grid)
    assert "| 247 | 393 | 311 | -10.0 | 11 |" in md


@pytest.mark.slow
def test_report_is_byte_identical_across_builds(built, tmp_path):
    folder = tmp_path / "fixture"  # the same folder name: the header line names it
    shutil.copytree(FIXTURE, folder)
    build_report(folder)
    assert (folder / "report.md").read_bytes() == (built[0] / "report.md").read_bytes()
    assert (folder / "report.html").read_bytes() == (built[0] / "report.html").read_bytes()
    for png in (built[0] / "plots").glob("*.png"):
        assert (folder / "plots" / png.name).read_bytes() == png.read_bytes(), png.name


@pytest.mark.slow
@pytest.mark.skipif(report.find_chromium() is None, reason="no Chromium on the PATH (apt-get install chromium)")
def test_pdf_with_chromium(tmp_path):
    folder = tmp_path / "pdf"
    shutil.copytree(FIXTURE, folder)
    build_report(folder, pdf=True)
    data = (folder / "report.pdf").read_bytes()
    assert data.startswith(b"%PDF") and len(data) > 50_000
    assert b"/CreationDate (D:00000000000000" in data  # the date stamp is zeroed: same HTML, same PDF
    assert not list(folder.glob(".report-*"))


def test_pdf_skipped_with_a_note_without_chromium(folder, monkeypatch, capsys):
    monkeypatch.setattr(report, "find_chromium", lambda: None)
    _fast_plots(monkeypatch, None)
    build_report(folder, pdf=True)
    assert not (folder / "report.pdf").exists() and (folder / "report.html").is_file()
    assert "report.pdf not made: no Chromium" in capsys.readouterr().err


@pytest.mark.slow
def test_missing_optional_inputs_give_notes(folder):
    for name in ("sobol_rms.csv", "sobol_bands.csv", "sobol_convergence.csv", "morris.csv", "levels",
                 "rms_histograms.csv", "samples_rms_monte_carlo.csv", "summary.csv", "failures.csv",
                 "provenance.csv"):
        target = folder / name
        shutil.rmtree(target) if target.is_dir() else target.unlink()
    html_path, md_path = build_report(folder)
    md = md_path.read_text(encoding="utf-8")
    assert "sobol_rms.csv is absent" in md and "morris.csv is absent" in md
    assert "summary.csv is absent" in md and "levels/margins.csv is absent" in md
    assert "levels/excess.csv is absent" in md and "levels/load_factors.csv is absent" in md
    assert "provenance.csv is absent" in md and "levels/trade_<unit>.csv are absent" in md
    assert "WARNING" not in md
    pngs = sorted(p.name for p in (folder / "plots").glob("*.png"))
    assert pngs == sorted([f"psd_BOX-{u}_{q}_z.png" for u in "AB" for q in ("accel", "force")]
                          + [f"coupled_vs_bare_BOX-{u}.png" for u in "AB"])


def test_missing_folder_or_manifest(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        build_report(tmp_path / "nope")
    (tmp_path / "summary.csv").write_text("unit\nA\n")
    with pytest.raises(InputError, match="manifest.json"):
        build_report(tmp_path)


def _fast_plots(monkeypatch, built_folder, fail=None):
    """Replace every plot function by a copy of a prebuilt PNG (fast); ``fail`` raises instead."""
    png = next((built_folder / "plots").glob("*.png")).read_bytes() if built_folder is not None else b"png"
    calls = []

    def fake(name):
        def draw(results, *args, **kwargs):
            calls.append(name)
            if name == fail and calls.count(name) == 2:
                raise RuntimeError("plot failed")
            Path(args[-1]).write_bytes(png)
            return Path(args[-1])
        return draw

    for name in ("plot_psd_bands", "plot_levels", "plot_rms_histogram", "plot_sobol_bars", "plot_sobol_map",
                 "plot_morris", "plot_sobol_convergence", "plot_executive", "plot_coupled_vs_bare"):
        monkeypatch.setattr(plots, name, fake(name))
    try:
        from impmob_uq.study import plots_levels
    except ImportError:  # the levels figures are optional
        plots_levels = None
    for name in ("plot_trade", "plot_load_factors", "plot_statistic_and_specs"):
        if plots_levels is not None and hasattr(plots_levels, name):
            monkeypatch.setattr(plots_levels, name, fake(name))
    return calls


@pytest.mark.slow
def test_build_is_atomic(folder, built, monkeypatch):
    calls = _fast_plots(monkeypatch, built[0], fail="plot_sobol_map")  # the second map raises
    with pytest.raises(RuntimeError, match="plot failed"):
        build_report(folder)
    assert calls.count("plot_sobol_map") == 2 and len(calls) > 10
    assert not (folder / "report.html").exists() and not (folder / "report.md").exists()
    assert not (folder / "plots").exists()
    assert not list(folder.glob(".report-*"))


@pytest.mark.slow
def test_rebuild_keeps_previous_report_on_failure(built, tmp_path, monkeypatch):
    folder = tmp_path / "done"
    shutil.copytree(built[0], folder)
    before = (folder / "report.html").read_bytes(), (folder / "report.md").read_bytes()
    plots_before = {p.name: p.read_bytes() for p in (folder / "plots").glob("*.png")}
    _fast_plots(monkeypatch, built[0])
    monkeypatch.setattr(report, "_render_html", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        build_report(folder)
    assert ((folder / "report.html").read_bytes(), (folder / "report.md").read_bytes()) == before
    assert {p.name: p.read_bytes() for p in (folder / "plots").glob("*.png")} == plots_before
    assert not list(folder.glob(".report-*"))


# ------------------------------------------------------------------------------- plots
PLOTS = [
    (plots.plot_coupled_vs_bare, "BOX-A"),
    (plots.plot_psd_bands, "BOX-A/accel/z"),
    (plots.plot_psd_bands, "BOX-B/force/z"),
    (plots.plot_levels, "BOX-B"),
    (plots.plot_rms_histogram, "BOX-A/accel/z"),
    (plots.plot_sobol_bars, "BOX-A/accel/z"),
    (plots.plot_sobol_map, "BOX-B/accel/z"),
    (plots.plot_morris, "BOX-A/force/z"),
    (plots.plot_sobol_convergence, "BOX-B/accel/z"),
]


@pytest.mark.parametrize("func, what", PLOTS, ids=[f.__name__ for f, _ in PLOTS])
def test_plot_written_with_expected_size(func, what, tmp_path):
    out = func(FIXTURE, what, tmp_path / "sub" / "fig.png")
    assert out == tmp_path / "sub" / "fig.png"
    assert _png_shape(out) == plots.FIGURE_PIXELS
    # data were drawn: coloured ink in the inner region (blank axes: 0, see the test below); the
    # Morris chart of the fixture has only three markers (0.06 % of the region), the others >= 2 %
    assert _data_ink(out) > (4e-4 if func is plots.plot_morris else 0.01)


def test_blank_figure_has_no_data_ink(tmp_path):
    """The ink check above fails a figure with axes, labels and grid but no data."""
    fig = plots._figure()
    ax = fig.add_subplot()
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("ASD [g$^2$/Hz]")
    ax.grid(True)
    ax.set_title("empty")
    out = plots._save(fig, tmp_path / "blank.png")
    assert _data_ink(out) < 1e-4


@pytest.mark.parametrize("func, what", PLOTS, ids=[f.__name__ for f, _ in PLOTS])
def test_plot_skipped_without_inputs(func, what, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert func(empty, what, tmp_path / "fig.png") is None
    assert func(FIXTURE, "NO-SUCH/accel/z" if "/" in what else "NO-SUCH", tmp_path / "fig.png") is None
    assert not (tmp_path / "fig.png").exists()


def test_histogram_from_samples_when_no_histogram_file(tmp_path):
    frames = {"samples_rms_monte_carlo": pd.read_csv(FIXTURE / "samples_rms_monte_carlo.csv"),
              "rms_histograms": None}
    out = plots.plot_rms_histogram(frames, "BOX-A/accel/z", tmp_path / "h.png")
    assert out is not None and _png_shape(out) == plots.FIGURE_PIXELS


def test_level_specs_read_header_grms():
    specs = plots.ResultsFolder(FIXTURE).level_specs("BOX-B")
    assert list(specs) == ["qualification", "acceptance", "force_limit", "blanket_3dB", "blanket_6dB",
                           "qualification_notched"]
    assert specs["qualification"].grms == pytest.approx(143.262)  # the file's "# grms:" header line
    assert specs["qualification"].spec.grms() == pytest.approx(143.262, rel=1e-4)
    assert specs["blanket_3dB"].label == "blanket +3 dB"


def test_input_spec_from_study_copy():
    spec = plots.ResultsFolder(FIXTURE).input_spec()
    assert spec.grms() == pytest.approx(14.1, abs=0.05)  # the GEVS-like start + segments


def test_bad_level_file_is_input_error(folder):
    (folder / "levels" / "BOX-A_qualification.csv").write_text("f,psd\n1,2\n")
    with pytest.raises(InputError, match="BOX-A_qualification.csv.*frequency_hz"):
        plots.ResultsFolder(folder).level_specs("BOX-A")


def test_executive_figure_has_data(tmp_path):
    out = plots.plot_executive(FIXTURE, tmp_path / "exec.png")
    assert _png_shape(out) == plots.FIGURE_PIXELS and _data_ink(out) > 0.05
    empty = tmp_path / "empty"
    empty.mkdir()
    assert plots.plot_executive(empty, tmp_path / "none.png") is None


def test_frequency_ticks_are_the_standard_ones():
    fig = plots._figure()
    ax = fig.add_subplot()
    ax.plot([20, 2000], [1, 2])
    plots._loglog(ax, np.array([20.0, 2000.0]))
    assert list(ax.get_xticks()) == [20, 50, 100, 200, 500, 1000, 2000]
    assert [t.get_text() for t in ax.get_xticklabels()] == ["20", "50", "100", "200", "500", "1000", "2000"]


@pytest.mark.parametrize("func, what", PLOTS, ids=[f.__name__ for f, _ in PLOTS])
def test_legends_do_not_cover_data(func, what, tmp_path, monkeypatch):
    # every legend lies outside its axes (right of them), so it never hides a curve
    figs = []
    save = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, out: (figs.append(fig), save(fig, out))[1])
    func(FIXTURE, what, tmp_path / "fig.png")
    fig = figs[0]
    renderer = fig.canvas.get_renderer()
    for ax in fig.axes:
        leg = ax.get_legend()
        if leg is None:
            continue
        box, frame = leg.get_window_extent(renderer), ax.get_window_extent(renderer)
        assert box.x0 >= frame.x1 - 1, (func.__name__, box, frame)


_NO_CHROMIUM = "no Chromium on the PATH (apt-get install chromium; .ci/run installs it)"


@pytest.mark.parametrize("case", [
    "no-pdf",
    "pdf-without-chromium",
    pytest.param("pdf", marks=[pytest.mark.slow, pytest.mark.skipif(report.find_chromium() is None,
                                                                    reason=_NO_CHROMIUM)]),
])
def test_while_printing_runs_once_and_its_error_comes_back(tmp_path, monkeypatch, case):
    # the results writer formats the sample designs while Chromium prints (a core is idle then):
    # the callable runs exactly once, before the documents are moved into place, with a PDF,
    # without one, and when a PDF is asked for but no Chromium is found; its error is raised by
    # build_report, not lost in the thread
    if case == "pdf-without-chromium":
        monkeypatch.setattr(report, "find_chromium", lambda: None)
    pdf = case != "no-pdf"
    folder = tmp_path / "fixture"
    shutil.copytree(FIXTURE, folder)
    (folder / "report.html").unlink(missing_ok=True)
    calls = []
    build_report(folder, pdf=pdf, while_printing=lambda: calls.append((folder / "report.html").exists()))
    assert calls == [False]
    assert (folder / "report.pdf").is_file() == (case == "pdf")

    def fails():
        raise OSError("disk full while writing design_sobol.csv.gz")

    with pytest.raises(OSError, match="disk full"):
        build_report(folder, pdf=pdf, while_printing=fails)
