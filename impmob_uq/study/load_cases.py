"""A study with ``[[load_cases]]``: one uncertainty run per base-input axis, side by side.

Each case is the study itself with that case's base input (:meth:`Study.for_load_case`): the
same carrier, units, parameters, designs and seed, so the cases differ only by their input and
the axes can be compared sample for sample. :func:`run_load_cases` runs them one after the other
through :func:`~impmob_uq.study.run.run_study` and returns a :class:`LoadCasesResult`;
:func:`impmob_uq.io.results.write_results` writes each case's full results folder under the
study's folder (``<study>/<case>/``) beside the axes-side-by-side summary and report.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping

import pandas as pd

from .. import __version__

__all__ = ["LoadCasesResult", "run_load_cases", "cases_summary"]


@dataclass(frozen=True)
class LoadCasesResult:
    """A finished study with load cases, in memory.

    Attributes
    ----------
    study : Study
        The study with its ``load_cases``.
    cases : mapping
        Case name -> :class:`~impmob_uq.study.result.StudyResult` of that case, in file order.
    """

    study: Any
    cases: Mapping[str, Any]
    run_info: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "cases", MappingProxyType(dict(self.cases)))

    @property
    def name(self) -> str:
        """The study name (the results folder's name)."""
        return self.study.name

    @property
    def n_failures(self) -> int:
        """Failed model runs over all cases and designs."""
        return sum(r.n_failures for r in self.cases.values())

    @property
    def notes(self) -> tuple[str, ...]:
        """Each case's notes, prefixed by the case name."""
        return tuple(f"{name}: {n}" for name, r in self.cases.items() for n in r.notes)

    @property
    def summary(self) -> pd.DataFrame:
        """Per case and unit: the case's summary row (:func:`cases_summary`)."""
        return cases_summary(self)

    @property
    def manifest(self) -> dict:
        """Science facts of the whole study: version, study hash, the cases and their inputs."""
        s = self.study
        return {
            "package": "impmob_uq", "version": __version__, "study": s.name, "kind": "uq-load-cases",
            "description": s.info.description, "study_file": s.file_name, "study_sha256": s.sha256,
            "seed": s.seed,
            "load_cases": [{"name": c.name, "direction": c.direction, "input_grms": float(c.spec.grms() * c.scale**0.5),
                            "folder": c.name} for c in s.load_cases],
        }


def cases_summary(result: LoadCasesResult) -> pd.DataFrame:
    """Long table: one row per (load case, unit) with the case's direction and summary columns."""
    parts = []
    for c in result.study.load_cases:
        df = result.cases[c.name].summary
        if df is None:
            continue
        df = df.copy()
        df.insert(0, "direction", c.direction)
        df.insert(0, "load_case", c.name)
        parts.append(df)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def run_load_cases(study, run_case, chunk_dir=None, quiet: bool = False, **kwargs) -> LoadCasesResult:
    """Run every load case of ``study`` with ``run_case(case_study, chunk_dir=..., **kwargs)``
    (:func:`~impmob_uq.study.run.run_study`); each case's chunks go to ``chunk_dir/<case>``."""
    from pathlib import Path

    results, info = {}, {}
    for c in study.load_cases:
        if not quiet:
            print(f"load case {c.name}: base input along {c.direction}", flush=True)
        sub = study.for_load_case(c.name)
        cdir = None if chunk_dir is None else Path(chunk_dir) / c.name
        results[c.name] = run_case(sub, chunk_dir=cdir, quiet=quiet, **kwargs)
        info[c.name] = dict(results[c.name].run_info)
    return LoadCasesResult(study, results, {"load_cases": info})
