"""The results folder (``docs/results_folder.md``): one writer, one reader.

:func:`write_results` writes a study's result object as a folder, built in
``<root>/.<name>.partial`` and published atomically; :func:`read_results` (a lazy
:class:`ResultsFolder`) reads one back, or wraps a result still in memory, for the report and the
plots. A leaf: the science runs without it.

The science files are byte-identical for identical inputs and seed on any machine, whatever
extras are installed: tables are CSV with 6 significant digits, tables longer than
``LARGE_ROWS`` rows are gzip-compressed CSV (``.csv.gz``, no time stamp), and the facts of a
particular run (timings, backend, host, date) go to ``run_info.json``, which git does not track.
"""

from __future__ import annotations

import gzip
import io
import json
import re
import shutil
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from ..errors import InputError
from ..levels.spec import BreakpointSpec
from .publish import publish_folder

__all__ = ["write_results", "read_results", "ResultsFolder", "LevelSpec", "as_results", "LARGE_ROWS"]

#: tables (and sample designs) with more rows than this are written gzip-compressed
LARGE_ROWS = 5000
#: the float format of every science table
FLOAT_FORMAT = "%.6g"

_PSD_UNITS = {"accel": "g^2/Hz", "free_accel": "g^2/Hz", "modal": "g^2/Hz", "force": "N^2/Hz"}
_RMS_UNITS = {"accel": "g", "free_accel": "g", "modal": "g", "force": "N"}
_KIND_ORDER = ("qualification", "acceptance", "force_limit")
_NOT_SPECS = {"margins", "margins_bands", "force_limits"}
_GRMS_RE = re.compile(r"(?i)\b(?:g?rms)\b\s*[:=]\s*([-+0-9.eE]+)|([-+0-9.eE]+)\s*g?rms\b")


# --------------------------------------------------------------------------------------------
# writing
# --------------------------------------------------------------------------------------------
def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


def _write_text(path: Path, text: str, *, compress: bool = False) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    data = text.encode("utf-8")
    if compress:
        path = path.with_name(path.name + ".gz")
        buf = io.BytesIO()
        with gzip.GzipFile(filename="", mode="wb", fileobj=buf, mtime=0, compresslevel=6) as gz:
            gz.write(data)
        data = buf.getvalue()
    path.write_bytes(data)
    return path


def write_table(frame: pd.DataFrame, path: Path, *, header: str = "") -> Path:
    """One table as CSV (``FLOAT_FORMAT``), gzip-compressed when longer than ``LARGE_ROWS``."""
    text = header + frame.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
    return _write_text(path, text, compress=len(frame) > LARGE_ROWS)


def write_spec(path: Path, spec, note: str) -> Path:
    """A breakpoint spec with its note, grms and unit as ``#`` header lines."""
    header = f"# {note}\n# grms: {spec.grms():.6g}\n# unit: {spec.unit}\n"
    return write_table(spec.to_table(), path, header=header)


def _write_design(design, path: Path) -> Path:
    return _write_text(path, design.to_csv_text(), compress=design.n_samples > LARGE_ROWS)


def _is_design(result, key: str) -> bool:
    return key.startswith("design_") and key[len("design_"):] in result.designs


def _unread(result, key: str) -> bool:
    """Files the report does not read: the sample designs and the per-sample rms of every
    design but the Monte Carlo one (its histograms)."""
    return _is_design(result, key) or (key.startswith("samples_rms_") and key != "samples_rms_monte_carlo")


def _write_unread(result, folder: Path) -> None:
    """The files of :func:`_unread` (the designs: 17 digits, the largest files)."""
    for key, frame in result.tables.items():
        if _is_design(result, key):
            _write_design(result.designs[key[len("design_"):]], folder / f"{key}.csv")
        elif _unread(result, key):
            write_table(frame, folder / f"{key}.csv")


def _write_study_files(result, folder: Path, *, unread: bool = True) -> None:
    """Every table and spec of ``result`` (those the report does not read only with ``unread``)."""
    (folder / "study.toml").write_text(result.study.text, encoding="utf-8", newline="\n")
    for key, frame in result.tables.items():
        if not _unread(result, key):
            write_table(frame, folder / f"{key}.csv")
    if unread:
        _write_unread(result, folder)
    for key, (spec, note) in result.specs.items():
        write_spec(folder / f"{key}.csv", spec, note)
    if result.messages:
        _write_text(folder / "levels" / "UNDER-COVERS.txt", "\n".join(result.messages) + "\n")


def _write_load_cases(result, folder: Path, *, report: bool, quiet: bool) -> None:
    """``<study>/<case>/`` per load case (a complete results folder each), then ``study.toml``,
    ``load_cases_summary.csv``, ``manifest.json`` and the side-by-side report."""
    for sub in result.cases.values():
        write_results(sub, folder, report=report, quiet=True)
        info = folder / sub.name / "run_info.json"
        info.unlink(missing_ok=True)  # the case timings go to the study's run_info.json
    (folder / "study.toml").write_text(result.study.text, encoding="utf-8", newline="\n")
    write_table(result.summary, folder / "load_cases_summary.csv",
)
    manifest = dict(result.manifest)
    (folder / "manifest.json").write_text(_json(manifest), encoding="utf-8")
    if report:
        from ..study.report_load_cases import build_load_cases_report

        build_load_cases_report(folder, quiet=quiet)
    manifest["files"] = sorted({str(p.relative_to(folder)) for p in folder.rglob("*")
                                if p.is_file() and p.name != "run_info.json"} | {"manifest.json"})
    (folder / "manifest.json").write_text(_json(manifest), encoding="utf-8")


def _json(obj) -> str:
    return json.dumps(obj, indent=1, sort_keys=False) + "\n"


def write_results(result, results_root="results", *, report: bool = True, quiet: bool = False) -> Path:
    """Write ``result`` as ``<results_root>/<name>/`` and return the published folder.

    Parameters
    ----------
    result : StudyResult, or the result object of another study kind (it writes its own files
        through its ``write(folder)`` method)
    results_root : path-like
    report : bool
        Also draw the figures and write ``report.md`` / ``report.html`` (uncertainty studies).
    quiet : bool
        No progress lines.

    The folder is assembled in ``<results_root>/.<name>.partial`` and renamed only when complete,
    so a failed or interrupted write never leaves a folder that looks finished.
    """
    from ..progress import phase

    root = Path(results_root)
    final = root / result.name
    partial = root / f".{result.name}.partial"
    if partial.exists():
        shutil.rmtree(partial)
    partial.mkdir(parents=True)
    try:
        with phase(f"writing {final}", enabled=not quiet):
            if hasattr(result, "write"):
                result.write(partial)
            elif hasattr(result, "cases"):  # a study with load cases: a folder per case, then the axes side by side
                _write_load_cases(result, partial, report=report, quiet=quiet)
            else:
                _write_study_files(result, partial, unread=False)
                manifest = dict(result.manifest)
                (partial / "manifest.json").write_text(_json(manifest), encoding="utf-8")
                if report:  # the files the report does not read are written while Chromium prints
                    from ..study.report import build_report

                    build_report(partial, quiet=quiet, pdf=True,
                                 n_jobs=int((getattr(result, "run_info", None) or {}).get("n_jobs") or 1),
                                 while_printing=lambda: _write_unread(result, partial))
                else:
                    _write_unread(result, partial)
                manifest["files"] = sorted(str(p.relative_to(partial)) for p in partial.rglob("*")
                                           if p.is_file() and p.name != "run_info.json") + ["manifest.json"]
                manifest["files"] = sorted(set(manifest["files"]))
                (partial / "manifest.json").write_text(_json(manifest), encoding="utf-8")
        if getattr(result, "run_info", None):
            (partial / "run_info.json").write_text(_json(dict(result.run_info)), encoding="utf-8")
        publish_folder(partial, final)
    except BaseException:
        shutil.rmtree(partial, ignore_errors=True)
        raise
    return final


def read_results(folder) -> "ResultsFolder":
    """A finished results folder, read lazily (tables on first use).

    Raises
    ------
    InputError
        If ``folder`` is not a folder.
    """
    return ResultsFolder(folder)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class LevelSpec:
    """A breakpoint spec of ``levels/<unit>_<kind>.csv``.

    Attributes
    ----------
    unit, kind : str
        Unit name and kind (``qualification``, ``acceptance``, ``force_limit``, ``blanket_3dB``...).
    spec : BreakpointSpec
        The breakpoints [Hz, g^2/Hz or N^2/Hz].
    table : pandas.DataFrame
        The file's table (``frequency_hz``, ``asd``, ``slope_db_oct``).
    grms : float
        Overall rms quoted in the file's header comment, else the exact integral [g] (or [N]).
    comment : str
        The header comment lines, joined.
    """

    unit: str
    kind: str
    spec: BreakpointSpec
    table: pd.DataFrame
    grms: float
    comment: str

    @property
    def label(self) -> str:
        """Reader-facing name, e.g. ``"blanket +3 dB"`` or ``"force limit"``."""
        return spec_label(self.kind)


def spec_label(kind: str) -> str:
    """Reader-facing name of a level kind: ``"blanket_3dB"`` -> ``"blanket +3 dB"``."""
    m = re.fullmatch(r"blanket_([-+0-9.]+)dB", str(kind))
    if m:
        return f"blanket +{m.group(1).lstrip('+')} dB"
    return str(kind).replace("_", " ")


def _kind_key(kind: str):
    if kind in _KIND_ORDER:
        return (_KIND_ORDER.index(kind), 0.0, kind)
    m = re.fullmatch(r"blanket_([-+0-9.]+)dB", kind)
    if m:
        try:
            return (len(_KIND_ORDER), float(m.group(1)), kind)
        except ValueError:
            pass
    return (len(_KIND_ORDER) + 1, 0.0, kind)


class ResultsFolder:
    """Lazy, cached reader of a results folder.

    Parameters
    ----------
    path : path-like, optional
        The folder; it must exist.
    frames : dict, optional
        In-memory frames instead of (or before) files, keyed by the relative file name without
        ``.csv`` (``"psd_percentiles"``, ``"levels/margins"``, ``"levels/BOX-A_qualification"``);
        ``"manifest"`` may hold the manifest dict.
    headers : dict, optional
        ``name -> (comment, grms)`` of in-memory level specs (what the ``#`` lines of the file say).
    texts : dict, optional
        In-memory text files (``"study.toml"``).
    as_written : bool
        Give in-memory frames as their CSV file would read back (dtypes, NaN for None), so that a
        report from memory equals the report from the folder.

    Raises
    ------
    InputError
        If ``path`` is given and is not a folder.
    """

    def __init__(self, path=None, frames=None, *, headers=None, texts=None, as_written=False) -> None:
        self.path = None if path is None else Path(path)
        if self.path is not None and not self.path.is_dir():
            raise InputError(f"results folder {str(self.path)!r} does not exist or is not a folder")
        self._frames = dict(frames or {})
        self._headers = dict(headers or {})
        self._texts = dict(texts or {})
        self._as_written = bool(as_written)
        self._cache: dict[str, pd.DataFrame | None] = {}

    @classmethod
    def from_result(cls, result) -> "ResultsFolder":
        """A view of a :class:`~impmob_uq.study.result.StudyResult` still in memory, read like the
        folder :func:`write_results` would write."""
        frames = dict(result.tables)
        headers = {}
        for key, (spec, note) in result.specs.items():
            frames[key] = spec.to_table()
            headers[key] = (note, float(spec.grms()))
        frames["manifest"] = dict(result.manifest)
        return cls(frames=frames, headers=headers, texts={"study.toml": result.study.text}, as_written=True)

    def text(self, name: str) -> str | None:
        """A text file of the folder (``study.toml``), or None when absent."""
        if name in self._texts:
            return self._texts[name]
        path = self.file(name)
        return None if path is None else path.read_text(encoding="utf-8")

    # raw access ---------------------------------------------------------------------------
    def file(self, name: str) -> Path | None:
        """Path of ``<name>.csv`` (or ``name`` as given) if it exists, else None."""
        if self.path is None:
            return None
        for candidate in (self.path / name, self.path / f"{name}.csv", self.path / f"{name}.csv.gz"):
            if candidate.is_file():
                return candidate
        return None

    def frame(self, name: str) -> pd.DataFrame | None:
        """The table ``<name>.csv`` (``#`` lines are comments), or None when absent.

        Raises
        ------
        InputError
            If the file exists but does not parse as CSV.
        """
        if name in self._frames:
            value = self._frames[name]
            if value is None or not self._as_written:
                return value
            if name not in self._cache:  # as the file would read: same dtypes, NaN for None
                text = value.to_csv(index=False, float_format=FLOAT_FORMAT, lineterminator="\n")
                self._cache[name] = pd.read_csv(io.StringIO(text), comment="#", skipinitialspace=True)
            return self._cache[name]
        if name not in self._cache:
            path = self.file(name)
            frame = None
            if path is not None:
                try:
                    frame = pd.read_csv(path, comment="#", skipinitialspace=True)
                except pd.errors.EmptyDataError:
                    frame = pd.DataFrame()
                except (pd.errors.ParserError, UnicodeDecodeError) as exc:
                    raise InputError(f"results file {str(path)!r} is not a readable CSV table: {exc}") from exc
                frame.columns = [str(c).strip() for c in frame.columns]
            self._cache[name] = frame
        return self._cache[name]

    def manifest(self) -> dict:
        """``manifest.json`` as a dict (empty when absent).

        Raises
        ------
        InputError
            If the file exists but is not a JSON object.
        """
        if "manifest" in self._frames:
            return dict(self._frames["manifest"] or {})
        path = self.file("manifest.json")
        if path is None:
            return {}
        try:
            data = json.loads(path.read_text(encoding="utf-8"))
        except (json.JSONDecodeError, UnicodeDecodeError) as exc:
            raise InputError(f"results file {str(path)!r} is not valid JSON: {exc}") from exc
        if not isinstance(data, dict):
            raise InputError(f"results file {str(path)!r}: expected a JSON object, got {type(data).__name__}")
        return data

    # derived views ------------------------------------------------------------------------
    def channels(self, quantities=None) -> list[str]:
        """Channel names, from ``channels.csv`` else the other tables, optionally by quantity."""
        names: list[str] = []
        ch = self.frame("channels")
        if ch is not None and "channel" in ch:
            names = [str(c) for c in ch["channel"]]
        else:
            for source in ("psd_percentiles", "rms_statistics", "sobol_rms"):
                t = self.frame(source)
                if t is not None and "channel" in t:
                    names = list(dict.fromkeys(str(c) for c in t["channel"]))
                    break
        if quantities is not None:
            names = [c for c in names if channel_quantity(c) in set(quantities)]
        return names

    def units(self) -> list[str]:
        """Unit names in file order (``summary.csv``, else the channels, else ``levels/``)."""
        s = self.frame("summary")
        if s is not None and "unit" in s and len(s):
            return list(dict.fromkeys(str(u) for u in s["unit"]))
        units = list(dict.fromkeys(c.split("/")[0] for c in self.channels()))
        if units:
            return units
        return list(dict.fromkeys(u for u, _ in self._level_files()))

    def channel_info(self, channel: str) -> tuple[str, str]:
        """``(psd_unit, rms_unit)`` of a channel, from ``channels.csv`` else from its quantity."""
        ch = self.frame("channels")
        if ch is not None and {"channel", "psd_unit", "rms_unit"} <= set(ch.columns):
            row = ch[ch["channel"].astype(str) == channel]
            if len(row):
                return str(row["psd_unit"].iloc[0]), str(row["rms_unit"].iloc[0])
        q = channel_quantity(channel)
        return _PSD_UNITS.get(q, "unit^2/Hz"), _RMS_UNITS.get(q, "unit")

    def _level_files(self):
        keys = [k for k in self._frames if k.startswith("levels/")]
        names = [k.split("/", 1)[1] for k in keys]
        if self.path is not None and (self.path / "levels").is_dir():
            names += [p.stem for p in sorted((self.path / "levels").glob("*.csv"))]
        known = sorted(set(str(u) for u in self._known_units()), key=len, reverse=True)
        out = []
        for stem in dict.fromkeys(names):
            if stem in _NOT_SPECS:
                continue
            unit = next((u for u in known if stem.startswith(u + "_")), None)
            if unit is None:
                m = re.match(r"^(.+?)_(acceptance|qualification|force_limit|blanket_.+|generic.*)$", stem)
                if not m:
                    continue
                unit = m.group(1)
            out.append((unit, stem[len(unit) + 1:]))
        return out

    def _known_units(self):
        s = self.frame("summary")
        units = list(s["unit"]) if s is not None and "unit" in s else []
        return units + [c.split("/")[0] for c in self.channels()]

    def level_specs(self, unit: str) -> dict[str, LevelSpec]:
        """The breakpoint specs of a unit, ``kind -> LevelSpec``, qualification first.

        Raises
        ------
        InputError
            If a level file lacks ``frequency_hz``/``asd`` or is not a valid spec.
        """
        found = {}
        for u, kind in self._level_files():
            if u != unit:
                continue
            name = f"levels/{u}_{kind}"
            table = self.frame(name)
            if table is None or table.empty:
                continue
            where = str(self.file(name) or name)
            missing = {"frequency_hz", "asd"} - set(table.columns)
            if missing:
                raise InputError(f"level file {where!r} lacks column(s) {sorted(missing)}; "
                                 "expected frequency_hz, asd, slope_db_oct")
            psd_unit = "N^2/Hz" if kind.startswith("force") else "g^2/Hz"
            try:
                spec = BreakpointSpec(table["frequency_hz"].to_numpy(float), table["asd"].to_numpy(float),
                                      unit=psd_unit, name=f"{u} {kind}")
            except (ValueError, TypeError) as exc:
                raise InputError(f"level file {where!r} is not a valid breakpoint spec: {exc}") from exc
            comment, grms = self._header(name)
            found[kind] = LevelSpec(u, kind, spec, table, spec.grms() if grms is None else grms, comment)
        return {k: found[k] for k in sorted(found, key=_kind_key)}

    def _header(self, name: str) -> tuple[str, float | None]:
        if name in self._headers:
            return self._headers[name]
        path = self.file(name)
        if path is None:
            return "", None
        lines = []
        with open(path, encoding="utf-8") as fh:
            for line in fh:
                if not line.startswith("#"):
                    break
                lines.append(line.lstrip("#").strip())
        grms = None
        for line in lines:
            m = _GRMS_RE.search(line)
            if m:
                try:
                    grms = float(m.group(1) or m.group(2))
                    break
                except ValueError:
                    continue
        text = " ".join(line for line in lines if not re.fullmatch(r"(?i)(g?rms|unit)\s*[:=].*", line))
        return text, grms

    def input_spec(self) -> BreakpointSpec | None:
        """The base-acceleration input spec, or None.

        From ``input_spec.csv`` / ``levels/input_spec.csv`` (``frequency_hz``, ``asd``) when the
        runner writes one, else from ``[excitation]`` of the study copy ``study.toml`` (``spec``,
        ``start`` + ``segments`` or ``generic``, with ``scale_db``; in a load case's folder, from
        that case of ``[[load_cases]]``). Anything else: None.
        """
        for name in ("input_spec", "levels/input_spec"):
            t = self.frame(name)
            if t is not None and {"frequency_hz", "asd"} <= set(t.columns) and len(t) >= 2:
                try:
                    return BreakpointSpec(t["frequency_hz"].to_numpy(float), t["asd"].to_numpy(float), name="input")
                except (ValueError, TypeError):
                    return None
        text = self.text("study.toml")
        if text is None:
            return None
        import tomllib

        from impmob_uq.levels.spec import gevs_component_acceptance, gevs_component_qualification

        try:
            cfg = tomllib.loads(text)
            exc = cfg.get("excitation", {})
            if not exc and "load_cases" in cfg:  # a load case's folder: its own case's input
                case = self.manifest().get("study")
                exc = next((c for c in cfg["load_cases"] if c.get("name") == case), {})
            name = str(exc.get("name", "") or "input")
            if "spec" in exc:
                spec = BreakpointSpec.from_pairs(exc["spec"], name=name)
            elif "start" in exc:
                segs = [("slope", s["slope_db_oct"], s["to_hz"]) if "slope_db_oct" in s
                        else ("level", s["level"], s["to_hz"]) for s in exc.get("segments", [])]
                spec = BreakpointSpec.from_slopes(exc["start"], segs, name=name)
            elif exc.get("generic") == "gevs_qualification":
                spec = gevs_component_qualification()
            elif exc.get("generic") == "gevs_acceptance":
                spec = gevs_component_acceptance()
            else:
                return None
            if exc.get("scale_db"):
                spec = spec.scaled_db(float(exc["scale_db"]))
            return spec
        except (tomllib.TOMLDecodeError, ValueError, TypeError, KeyError, AttributeError, UnicodeDecodeError):
            return None


def as_results(results) -> ResultsFolder:
    """A :class:`ResultsFolder` from a folder path, a dict of frames, or one already built."""
    if isinstance(results, ResultsFolder):
        return results
    if hasattr(results, "tables") and hasattr(results, "specs"):
        return ResultsFolder.from_result(results)
    if isinstance(results, dict):
        return ResultsFolder(frames=results)
    return ResultsFolder(results)


def channel_quantity(channel: str) -> str:
    """``"accel"`` of ``"BOX-A/accel/z"`` (the second field of a channel name)."""
    parts = str(channel).split("/")
    return parts[1] if len(parts) > 1 else ""


# --------------------------------------------------------------------------------------------
# drawing helpers
# --------------------------------------------------------------------------------------------
