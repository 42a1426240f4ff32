"""Where every input of a study comes from: the ``source`` keys and the data files' provenance lines.

A reviewer must be able to tell facts from assumptions and from invented examples. Each input
block of a study file (``[carrier]``, every ``[[units]]``, ``[excitation]``, every parameter
block, and the tables of the other kinds) may carry one short field,

* ``source = "<kind>: <where from>"``, e.g. ``"paper: Table 2"``, or
* ``source = { modes = "paper: Table 2", total_mass_kg = "assumption: see the file header" }``,
  one entry per key of the block when its keys come from different places,

with ``<kind>`` one of :data:`PROVENANCE_KINDS`. Every data file a study reads (carrier file,
modal and PSD tables, heritage data) says where it comes from itself: a CSV file in a comment
line ``# provenance: <kind>: <where from>``, a carrier JSON file in ``metadata.provenance``.

The readers turn them into :class:`Provenance` rows (``Study.provenance``), one per input; an
input without a source, or a data file without a provenance line, gets kind ``"unstated"``. The
runner writes them as the results table ``provenance.csv`` and the manifest's ``provenance`` list.
"""

from __future__ import annotations

import json
import re
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterable

from .config_reader import Table, describe_type, suggest

__all__ = ["PROVENANCE_KINDS", "UNSTATED", "Provenance", "parse_provenance", "file_provenance", "read_source",
           "source_rows", "file_row", "provenance_frame", "short_value", "modes_summary", "provenance_counts"]

#: what an input can be: a value of the paper, a result of our FE model, a measurement, an
#: assumption of ours, or invented (synthetic) data
PROVENANCE_KINDS = ("paper", "fe_model", "measured", "assumption", "synthetic")
#: kind of an input whose study file or data file does not say where it comes from
UNSTATED = "unstated"

_LINE_RE = re.compile(r"^\s*[#$]\s*provenance\s*:\s*(.*?)\s*$", re.IGNORECASE)  # "$": a Nastran comment
_HEAD_LINES = 40  # a CSV file's provenance line is among its first lines


@dataclass(frozen=True)
class Provenance:
    """One input of a study and where it comes from (a row of ``provenance.csv``).

    Attributes
    ----------
    input : str
        What it is (``"carrier"``, ``"unit MEPED modes"``, ``"parameters MEPED.f1 .. HRS.f1"``,
        ``"heritage file"``).
    value_or_file : str
        The value in short, or the data file as the study file names it.
    provenance : str
        Where it comes from (the text after ``"<kind>:"``); empty when unstated.
    kind : str
        One of :data:`PROVENANCE_KINDS`, or :data:`UNSTATED`.
    """

    input: str
    value_or_file: str
    provenance: str
    kind: str

    def as_dict(self) -> dict:
        return asdict(self)


def parse_provenance(text: Any) -> tuple[str, str] | None:
    """``"<kind>: <where from>"`` -> ``(kind, where from)``; None when it is not of that form."""
    if not isinstance(text, str) or ":" not in text:
        return None
    kind, _, rest = text.partition(":")
    kind, rest = kind.strip(), rest.strip()
    if kind not in PROVENANCE_KINDS or not rest:
        return None
    return kind, rest


def _expected() -> str:
    return f"'<kind>: <where from>' with kind one of {list(PROVENANCE_KINDS)}, e.g. 'paper: Table 2'"


def file_provenance(path) -> str | None:
    """A data file's own provenance line (``"<kind>: <where from>"``), or None when it has none.

    CSV and other text files: a comment line ``# provenance: ...`` among the first lines. JSON
    carrier files: ``metadata.provenance``.
    """
    path = Path(path)
    try:
        if path.suffix.lower() == ".json":
            meta = json.loads(path.read_text(encoding="utf-8")).get("metadata", {})
            value = meta.get("provenance") if isinstance(meta, dict) else None
            return value if isinstance(value, str) else None
        with path.open(encoding="utf-8") as fh:
            for _, line in zip(range(_HEAD_LINES), fh):
                m = _LINE_RE.match(line)
                if m:
                    return m.group(1)
    except (OSError, UnicodeDecodeError, ValueError, AttributeError):
        return None
    return None


def read_source(t: Table, name: str = "source") -> list[tuple[str | None, str, str]] | None:
    """The ``source`` key of block ``t``: ``[(key or None, kind, where from), ...]``.

    Returns ``[]`` when the block gives no source and None when it is malformed (recorded in
    ``t.problems`` with the key path, the value and what is expected).
    """
    if not t.has(name):
        return []
    raw = t.raw(name)
    if isinstance(raw, str):
        got = parse_provenance(raw)
        if got is None:
            t.add(name, f"{raw!r} does not say where the input comes from; expected {_expected()}")
            return None
        return [(None, *got)]
    if isinstance(raw, dict) and raw:
        out, ok = [], True
        keys = [k for k in t.allowed if k != name]
        for key, text in raw.items():
            where = f"{t.key(name)}.{key}"
            if key not in keys:
                t.problems.add(where, f"{key!r} is not a key of this block{suggest(key, keys)}; expected one of "
                               f"{sorted(keys)}")
                ok = False
                continue
            got = parse_provenance(text)
            if got is None:
                shown = repr(text) if isinstance(text, str) else describe_type(text)
                t.problems.add(where, f"{shown} does not say where {key!r} comes from; expected {_expected()}")
                ok = False
                continue
            out.append((key, *got))
        return out if ok else None
    t.add(name, f"expected a string {_expected()}, or a table of such strings by key, got {describe_type(raw)}")
    return None


def modes_summary(modes: Any) -> str:
    """``"6 modes 253-940 Hz, effective mass 8.216 kg"`` from ``[[f, m], ...]`` rows ("" if not such rows)."""
    try:
        f = [float(r[0]) for r in modes]
        m = sum(float(r[1]) for r in modes)
    except (TypeError, ValueError, IndexError, KeyError):
        return ""
    if not f or any(len(r) != 2 for r in modes):
        return ""
    span = f"{f[0]:g} Hz" if len(f) == 1 else f"{min(f):g}-{max(f):g} Hz"
    return f"{len(f)} mode{'s' if len(f) > 1 else ''} {span}, effective mass {m:.4g} kg"


def short_value(value: Any, limit: int = 72) -> str:
    """A value of the study file in a few characters (numbers with ``:g``)."""
    def fmt(v):
        if isinstance(v, bool):
            return str(v).lower()
        if isinstance(v, (int, float)):
            return f"{v:g}"
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{" + ", ".join(f"{k} = {fmt(x)}" for k, x in v.items()) + "}"
        return str(v)

    text = fmt(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def source_rows(t: Table, label: str, summary: str, values: dict | None = None,
                name: str = "source") -> list[Provenance]:
    """Provenance rows of block ``t`` (input ``label``, value ``summary``).

    A string source gives one row; a table source one row per key (``"<label> <key>"``, value from
    ``values`` or the block's raw value); no source gives one :data:`UNSTATED` row. Malformed
    sources are recorded as problems and give no row.
    """
    got = read_source(t, name)
    if got is None:
        return []
    if not got:
        return [Provenance(label, summary, "", UNSTATED)]
    values = values or {}
    rows = []
    for key, kind, text in got:
        if key is None:
            rows.append(Provenance(label, summary, text, kind))
        else:
            value = values.get(key, short_value(t.raw(key, "")) if t.has(key) else "(default)")
            rows.append(Provenance(f"{label} {key}", value, text, kind))
    return rows


def file_row(label: str, written_as: str, path) -> Provenance:
    """The row of one data file, from its own provenance line."""
    got = parse_provenance(file_provenance(path) or "")
    if got is None:
        return Provenance(label, written_as, "", UNSTATED)
    return Provenance(label, written_as, got[1], got[0])


def provenance_frame(rows: Iterable[Provenance]):
    """``provenance.csv``: columns input, value_or_file, provenance, kind (one row per input)."""
    import pandas as pd

    return pd.DataFrame([r.as_dict() for r in rows], columns=["input", "value_or_file", "provenance", "kind"])


def provenance_counts(rows: Iterable[Provenance]) -> str:
    """``"paper 9, assumption 6, ..."`` for ``describe()``; unstated inputs named."""
    rows = list(rows)
    counts = {k: sum(r.kind == k for r in rows) for k in PROVENANCE_KINDS + (UNSTATED,)}
    text = ", ".join(f"{k} {n}" for k, n in counts.items() if n)
    missing = [r.input for r in rows if r.kind == UNSTATED]
    if missing:
        text += "; no provenance: " + ", ".join(missing)
    return text
