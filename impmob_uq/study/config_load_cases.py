"""``[[load_cases]]``: base random inputs along several axes, one load case each.

A spacecraft unit is qualified along its three test axes, each with its own input spectrum.
A study with load cases runs its uncertainty analysis once per case, on the same samples (the
same seed and design), with the base input of that case as the mechanical source; results,
levels and margins come per case, and the report sets the axes side by side
(:mod:`impmob_uq.study.load_cases`).

Keys per case (docs/study_file_load_cases.md): ``name``, ``direction`` (a base direction of the
carrier), the spectrum as in ``[excitation]`` (``spec`` / ``start`` + ``segments`` /
``psd_file`` / ``generic``), ``scale_db``, ``description``, ``source``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from ..model import Excitation, Source
from .config_provenance import Provenance
from .config_reader import Table, suggest
from .config_system import _covers, _read_spectrum, _spectrum_rows

__all__ = ["LOAD_CASE_KEYS", "LoadCase", "read_load_cases", "check_directions"]

LOAD_CASE_KEYS = ("name", "direction", "spec", "start", "segments", "psd_file", "generic", "scale_db",
                  "description", "source")
#: a load case's name names its results folder: letters, digits, '_' and '-'
CASE_NAME_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_\-]*$")


@dataclass(frozen=True)
class LoadCase:
    """One base-drive load case.

    Attributes
    ----------
    name : str
        Case name (``"x"``), also its results sub-folder.
    direction : str
        Base direction of the carrier the input acts along.
    spec : BreakpointSpec [g^2/Hz]
        Input acceleration spectral density.
    scale : float [-]
        PSD factor ``10^(scale_db / 10)``.
    description : str
    path : str
        The table's key path (``load_cases[0]``), for messages.
    """

    name: str
    direction: str
    spec: object
    scale: float
    description: str
    path: str

    @property
    def excitation(self) -> Excitation:
        """The case's excitation: one base source [g^2/Hz]."""
        return Excitation((Source("base", self.direction, self.spec, self.scale),))

    def source_tuple(self):
        """The case as a source of :func:`impmob_uq.study.config_system.read_system`."""
        return ("base", self.direction, self.spec, self.scale, None)


def read_load_cases(root: Table, freq, rows: list[Provenance] | None = None) -> list[LoadCase] | None:
    """Read every ``[[load_cases]]`` table: None when the file has none, else the cases that read
    without a problem (the problems of the others are on the file)."""
    if not root.has("load_cases"):
        return None
    tables = root.tables("load_cases", LOAD_CASE_KEYS, required=True)
    cases, seen = [], set()
    for t in tables:
        name = t.string("name")
        if name is not None and not CASE_NAME_RE.match(name):
            t.add("name", f"{name!r}: expected letters, digits, '_' or '-' (it names the results sub-folder)")
            name = None
        elif name is not None and name in seen:
            t.add("name", f"{name!r} is used by another load case; expected unique names")
            name = None
        elif name is not None:
            seen.add(name)
        direction = t.string("direction")
        spec = _read_spectrum(t, "g^2/Hz", "the base-acceleration spectrum [g^2/Hz]", required=True)
        scale = t.number("scale_db", 0.0, unit="dB")
        description = t.string("description", "")
        key = next((k for k in ("spec", "start", "psd_file", "generic") if t.has(k)), "spec")
        if rows is not None:
            _spectrum_rows(t, f"load case {name}", spec, rows)
        if not _covers(t, key, spec, freq) or None in (name, direction, scale, description):
            continue
        cases.append(LoadCase(name, direction, spec, 10.0 ** (scale / 10.0), description, t.path))
    return cases


def check_directions(root: Table, cases: list[LoadCase], carrier_directions) -> bool:
    """Every case's direction is a base direction of the carrier (problems recorded on the file)."""
    ok = True
    for c in cases:
        if c.direction not in carrier_directions:
            root.problems.add(f"{c.path}.direction", f"{c.direction!r} is not a base direction of the carrier"
                              f"{suggest(c.direction, carrier_directions)}; expected one of "
                              f"{list(carrier_directions)}")
            ok = False
    return ok
