"""Typed, problem-collecting access to the tables of a parsed TOML study file.

Reading a study file must report *every* problem at once, each with its key path
(``units[2].modes``). :class:`Problems` collects ``"key.path: message"`` strings;
:class:`Table` wraps one TOML table, reports unknown keys (with a difflib "did you mean"
suggestion) when it is built, and has one reader per kind of value. A reader that finds a
problem records it and returns ``None``, so that the caller can go on reading and only skip
building the objects that depend on the bad value.

Numbers may be written as TOML numbers or as strings with a unit (``"6 kHz"``, ``"300 mm"``),
when the key declares a physical unit; a unit of the wrong kind is reported.
"""

from __future__ import annotations

import difflib
import math
import re
from pathlib import Path
from typing import Any, Iterable

__all__ = ["Problems", "Table", "MISSING", "UNIT_FACTORS", "describe_type"]

#: sentinel of a key without a default (required key)
MISSING = object()

#: accepted unit spellings per physical unit of a key -> factor to that unit
UNIT_FACTORS: dict[str, dict[str, float]] = {
    "Hz": {"Hz": 1.0, "kHz": 1e3},
    "kg": {"kg": 1.0, "g": 1e-3},
    "m": {"m": 1.0, "cm": 1e-2, "mm": 1e-3},
    "dB": {"dB": 1.0},
    "dB/oct": {"dB/oct": 1.0, "dB/octave": 1.0},
    "g^2/Hz": {"g^2/Hz": 1.0, "g2/Hz": 1.0},
    "N^2/Hz": {"N^2/Hz": 1.0, "N2/Hz": 1.0},
    "N m": {"N m": 1.0, "N.m": 1.0},
}


def _norm_unit(text: str) -> str:
    return text.replace(" ", "").replace("*", ".").lower()

_QUANTITY_RE = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(\S.*?)?\s*$")


def describe_type(value: Any) -> str:
    """Short description of a TOML value's type and value for messages."""
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, int):
        return f"the integer {value}"
    if isinstance(value, float):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {value!r}"
    if isinstance(value, list):
        return f"a list of {len(value)} item(s)"
    if isinstance(value, dict):
        return "a table"
    return f"{type(value).__name__} {value!r}"


def suggest(key: str, allowed: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the closest allowed key, or an empty string."""
    close = difflib.get_close_matches(key, list(allowed), n=1, cutoff=0.6)
    if not close:
        close = [a for a in allowed if a.lower() == key.lower()]
    return f" (did you mean {close[0]!r}?)" if close else ""


class Problems:
    """Ordered list of ``"key.path: message"`` problems found in a study file."""

    def __init__(self) -> None:
        self.items: list[str] = []

    def add(self, path: str, message: str) -> None:
        """Record one problem at ``path`` (a dotted key path; ``""`` for the whole file)."""
        text = f"{path}: {message}" if path else message
        if text not in self.items:
            self.items.append(text)

    def __len__(self) -> int:
        return len(self.items)

    def __bool__(self) -> bool:
        return bool(self.items)


class Table:
    """One TOML table of the study file, at key path ``path``.

    Parameters
    ----------
    problems : Problems
        Where problems are recorded.
    path : str
        Key path of the table (``"carrier"``, ``"units[2]"``).
    data : object
        The parsed value; anything but a dict is reported and read as an empty table.
    allowed : iterable of str
        Keys the table may hold; others are reported with a suggestion.
    base_dir : pathlib.Path
        Folder that relative file paths resolve against (the study file's folder).
    """

    def __init__(self, problems: Problems, path: str, data: Any, allowed: Iterable[str],
                 base_dir: Path | None = None) -> None:
        self.problems = problems
        self.path = path
        self.allowed = tuple(allowed)
        self.base_dir = base_dir or Path(".")
        self.ok = isinstance(data, dict)
        if not self.ok:
            problems.add(path, f"expected a table, got {describe_type(data)}")
            data = {}
        self.data = data
        for key in data:
            if key not in self.allowed:
                problems.add(self.key(key), f"unknown key{suggest(key, self.allowed)}; "
                             f"expected one of {sorted(self.allowed)}")

    # ---- helpers ---------------------------------------------------------------------------
    def key(self, name: str) -> str:
        """Key path of ``name`` inside this table."""
        return f"{self.path}.{name}" if self.path else name

    def has(self, name: str) -> bool:
        return name in self.data

    def add(self, name: str | None, message: str) -> None:
        """Record a problem at this table's key ``name`` (the table itself when None)."""
        self.problems.add(self.path if name is None else self.key(name), message)

    def raw(self, name: str, default: Any = None) -> Any:
        return self.data.get(name, default)

    def _get(self, name: str, default: Any, expected: str) -> tuple[bool, Any]:
        if name in self.data:
            return True, self.data[name]
        if default is MISSING:
            self.add(name, f"missing; expected {expected}")
            return False, None
        return False, default

    # ---- scalar readers --------------------------------------------------------------------
    def number(self, name: str, default: Any = MISSING, *, unit: str | None = None,
               gt: float | None = None, ge: float | None = None, lt: float | None = None,
               le: float | None = None) -> float | None:
        """A finite real number (int or float; with ``unit``, also ``"<value> <unit>"``)."""
        bracket = f" [{unit}]" if unit else ""
        found, value = self._get(name, default, f"a number{bracket}")
        if not found:
            return value
        x = self._to_number(name, value, unit)
        if x is None:
            return None
        return x if self._in_range(name, x, gt, ge, lt, le, unit) else None

    def _to_number(self, name: str, value: Any, unit: str | None, where: str | None = None) -> float | None:
        where = where or self.key(name)
        bracket = f" [{unit}]" if unit else ""
        if isinstance(value, str) and unit is not None:
            m = _QUANTITY_RE.match(value)
            if not m:
                self.problems.add(where, f"{value!r} is not a number with a unit; expected e.g. '1.5 {unit}'")
                return None
            spelled = (m.group(2) or unit).strip()
            factors = {_norm_unit(k): v for k, v in UNIT_FACTORS.get(unit, {unit: 1.0}).items()}
            factor = factors.get(_norm_unit(spelled))
            if factor is None:
                self.problems.add(where, f"unit {spelled!r} in {value!r} does not parse as {unit}; "
                                  f"expected one of {sorted(_spellings(unit))}")
                return None
            x = float(m.group(1)) * factor
        elif isinstance(value, bool) or not isinstance(value, (int, float)):
            self.problems.add(where, f"expected a number{bracket}, got {describe_type(value)}")
            return None
        else:
            x = float(value)
        if not math.isfinite(x):
            self.problems.add(where, f"{value!r} is not finite; expected a finite number{bracket}")
            return None
        return x

    def _in_range(self, name, x, gt, ge, lt, le, unit, where=None) -> bool:
        where = where or self.key(name)
        u = f" {unit}" if unit else ""
        for bound, ok, word in ((gt, lambda b: x > b, ">"), (ge, lambda b: x >= b, ">="),
                                (lt, lambda b: x < b, "<"), (le, lambda b: x <= b, "<=")):
            if bound is not None and not ok(bound):
                self.problems.add(where, f"{x:g}{u} is out of range; expected a value {word} {bound:g}{u}")
                return False
        return True

    def integer(self, name: str, default: Any = MISSING, *, ge: int | None = None,
                le: int | None = None) -> int | None:
        """An integer (a float with an integral value is refused: counts are whole numbers)."""
        found, value = self._get(name, default, "an integer")
        if not found:
            return value
        if isinstance(value, bool) or not isinstance(value, int):
            self.add(name, f"expected an integer, got {describe_type(value)}")
            return None
        return value if self._in_range(name, value, None, ge, None, le, None) else None

    def boolean(self, name: str, default: Any = MISSING) -> bool | None:
        found, value = self._get(name, default, "true or false")
        if not found:
            return value
        if not isinstance(value, bool):
            self.add(name, f"expected true or false, got {describe_type(value)}")
            return None
        return value

    def string(self, name: str, default: Any = MISSING, *, choices: Iterable[str] | None = None,
               nonempty: bool = True) -> str | None:
        choices = tuple(choices) if choices is not None else None
        expected = f"one of {list(choices)}" if choices else "a string"
        found, value = self._get(name, default, expected)
        if not found:
            return value
        if not isinstance(value, str):
            self.add(name, f"expected {expected}, got {describe_type(value)}")
            return None
        if nonempty and not value.strip():
            self.add(name, "empty; expected a non-empty string")
            return None
        if choices is not None and value not in choices:
            self.add(name, f"{value!r} is not allowed{suggest(value, choices)}; expected one of {list(choices)}")
            return None
        return value

    def file(self, name: str, default: Any = MISSING, *, what: str = "file") -> Path | None:
        """A path to an existing file, relative paths resolved against the study file's folder."""
        text = self.string(name, default)
        if text is None or text is default:
            return None if text is None else text
        path = Path(text).expanduser()
        if not path.is_absolute():
            path = (self.base_dir / path).resolve()
        if not path.is_file():
            where = "" if Path(text).is_absolute() else f" (resolved against {str(self.base_dir)!r})"
            self.add(name, f"{what} {text!r} not found{where}")
            return None
        return path

    # ---- compound readers ------------------------------------------------------------------
    def number_list(self, name: str, default: Any = MISSING, *, unit: str | None = None,
                    length: int | None = None, min_length: int = 1, gt: float | None = None,
                    ge: float | None = None, lt: float | None = None, le: float | None = None,
                    increasing: bool = False) -> list[float] | None:
        """A list of numbers (each checked like :meth:`number`)."""
        found, value = self._get(name, default, "a list of numbers")
        if not found:
            return value
        if not isinstance(value, list):
            self.add(name, f"expected a list of numbers, got {describe_type(value)}")
            return None
        if length is not None and len(value) != length:
            self.add(name, f"{len(value)} value(s); expected {length}")
            return None
        if len(value) < min_length:
            self.add(name, f"{len(value)} value(s); expected at least {min_length}")
            return None
        out, ok = [], True
        for i, v in enumerate(value):
            where = f"{self.key(name)}[{i}]"
            x = self._to_number(name, v, unit, where)
            if x is None or not self._in_range(name, x, gt, ge, lt, le, unit, where):
                ok = False
                continue
            out.append(x)
        if ok and increasing and any(b <= a for a, b in zip(out, out[1:])):
            self.add(name, f"{out} is not strictly increasing; expected increasing values")
            return None
        return out if ok else None

    def number_rows(self, name: str, default: Any = MISSING, *, columns: Iterable[str],
                    units: Iterable[str | None] | None = None, gt: float | None = None,
                    min_length: int = 1) -> list[tuple[float, ...]] | None:
        """A list of rows of numbers, ``[[a, b], [a, b], ...]``, one named column per entry.

        Every value is checked like :meth:`number` (with the column's unit, if any, and
        ``> gt``); problems name the entry, e.g. ``units.list[0].modes[2][1]``.
        """
        columns = tuple(columns)
        units = tuple(units) if units is not None else (None,) * len(columns)
        shape = "[" + ", ".join(columns) + "]"
        found, value = self._get(name, default, f"a list of {shape} rows")
        if not found:
            return value
        if not isinstance(value, list) or len(value) < min_length:
            self.add(name, f"expected a list of at least {min_length} {shape} row(s), got {describe_type(value)}")
            return None
        out, ok = [], True
        for i, row in enumerate(value):
            where = f"{self.key(name)}[{i}]"
            if not isinstance(row, list) or len(row) != len(columns):
                self.problems.add(where, f"expected a row {shape}, got {describe_type(row)}")
                ok = False
                continue
            cells = []
            for j, (v, unit) in enumerate(zip(row, units)):
                x = self._to_number(name, v, unit, f"{where}[{j}]")
                if x is None or not self._in_range(name, x, gt, None, None, None, unit, f"{where}[{j}]"):
                    ok = False
                    continue
                cells.append(x)
            out.append(tuple(cells))
        return out if ok else None

    def string_list(self, name: str, default: Any = MISSING, *, choices: Iterable[str] | None = None,
                    min_length: int = 1) -> list[str] | None:
        choices = tuple(choices) if choices is not None else None
        found, value = self._get(name, default, "a list of strings")
        if not found:
            return value
        if isinstance(value, str):
            value = [value]
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            self.add(name, f"expected a list of strings, got {describe_type(value)}")
            return None
        if len(value) < min_length:
            self.add(name, f"{len(value)} item(s); expected at least {min_length}")
            return None
        if choices is not None:
            bad = [v for v in value if v not in choices]
            if bad:
                hint = suggest(bad[0], choices)
                self.add(name, f"{bad} not allowed{hint}; expected items among {list(choices)}")
                return None
        return list(value)

    def table(self, name: str, allowed: Iterable[str], default: Any = MISSING) -> "Table | None":
        """Sub-table ``name`` (None if absent and optional, or not a table)."""
        if name not in self.data:
            if default is MISSING:
                self.add(name, "missing; expected a table")
            return None
        sub = Table(self.problems, self.key(name), self.data[name], allowed, self.base_dir)
        return sub if sub.ok else None

    def tables(self, name: str, allowed: Iterable[str], *, required: bool = False) -> list["Table"]:
        """Array of tables ``[[name]]`` (an empty list if absent and optional)."""
        if name not in self.data:
            if required:
                self.add(name, f"missing; expected one or more [[{self.key(name)}]] tables")
            return []
        value = self.data[name]
        if isinstance(value, dict):
            value = [value]
        if not isinstance(value, list):
            self.add(name, f"expected an array of tables [[{self.key(name)}]], got {describe_type(value)}")
            return []
        out = []
        for i, item in enumerate(value):
            sub = Table(self.problems, f"{self.key(name)}[{i}]", item, allowed, self.base_dir)
            if sub.ok:
                out.append(sub)
        return out

    def exclusive(self, names: Iterable[str], *, required: bool = True, what: str = "") -> str | None:
        """The one of ``names`` present; reports none or several (when ``required``)."""
        names = tuple(names)
        given = [n for n in names if n in self.data]
        if len(given) > 1:
            self.add(None, f"give only one of {list(names)}{what}; got {given}")
            return None
        if not given:
            if required:
                self.add(None, f"missing; give one of {list(names)}{what}")
            return None
        return given[0]


def _spellings(unit: str) -> set[str]:
    return set(UNIT_FACTORS.get(unit, {unit: 1.0}))


def unit_damping_ratios(t: Table, n_modes: int, *, required: bool = True) -> list[float] | None:
    """Per-mode viscous damping ratios of a unit from ``q`` or ``damping`` (one value, or one per
    mode; xi = 1 / (2 Q)), None with the problem recorded."""
    key = t.exclusive(("q", "damping"), required=required, what=" (Q or viscous damping ratio of the modes)")
    if key is None:
        return None
    value = t.raw(key)
    if isinstance(value, list):
        vals = t.number_list(key, length=n_modes, gt=0, le=None if key == "q" else 1.0)
    else:
        v = t.number(key, gt=0, le=None if key == "q" else 1.0)
        vals = None if v is None else [v] * n_modes
    if vals is None:
        return None
    return [0.5 / v for v in vals] if key == "q" else vals
