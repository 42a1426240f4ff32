"""Study (TOML file, TOML text or dict) -> validated frozen study object, every problem reported at once.

One door for every study kind: :func:`load_study` reads ``[study] kind`` and returns

* ``"uq"`` (the default): a :class:`Study`, the uncertainty study. Its file (documented key by
  key in ``docs/study_file.md``) names the analysis grid, the carrier, the equipment units, the
  excitation, the uncertain parameters, the sample designs, how to run them, which outputs to
  produce and how to derive test levels;
* ``"two_dof"``: a :class:`~impmob_uq.study.config_kinds.TwoDofStudy` (paper Sec. II);
* ``"metop_panel_fe"`` / ``"fe_validation"``: a
  :class:`~impmob_uq.study.config_kinds.FEValidationStudy` (impedance/mobility against CalculiX).

:func:`validate_study` returns the list of problems instead of raising. All kinds are read by
the same :class:`~impmob_uq.study.config_reader.Table` machinery.

Every problem found (unknown keys with a "did you mean" suggestion, wrong types, missing files,
values with units that do not parse, out-of-range values, targets naming unknown units, ...) is
collected as a ``"key.path: message"`` string; if there is any, :class:`StudyError` lists them
all. Entries of arrays of tables count from 0 (``units[0]`` is the first ``[[units]]``).
Relative paths resolve against the study file's folder (for a dict or TOML text: ``base_dir``,
by default the current folder).

Example
-------
>>> study = load_study("studies/quick.toml")            # doctest: +SKIP
>>> study.system, study.f_hz, study.space.names          # doctest: +SKIP
>>> load_study({"study": {"name": "sec2", "kind": "two_dof"}}).settings.damping1
0.05
"""

from __future__ import annotations

import hashlib
import json
import math
import re
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..model import CoupledSystem
from ..uq.parameters import ParameterSpace
from .config_load_cases import read_load_cases
from .config_kinds import (
    FE_KEYS,
    FEValidationStudy,
    TwoDofStudy,
    read_fe_validation,
    read_two_dof,
)
from .config_params import read_parameters
from .config_provenance import provenance_counts
from .config_reader import Problems, Table, describe_type
from .config_settings import (
    STUDY_KINDS,
    DesignSettings,
    LevelSettings,
    OutputSettings,
    RunSettings,
    StudyIdentity,
    StudyInfo,
    read_info,
    read_levels,
    read_outputs,
    read_run,
    read_sampling,
)
from .config_system import CarrierSettings, FrequencySettings, read_frequency, read_system

__all__ = [
    "StudyError",
    "StudyInfo",
    "Study",
    "TwoDofStudy",
    "FEValidationStudy",
    "load_study",
    "validate_study",
    "STUDY_KINDS",
    "FrequencySettings",
    "CarrierSettings",
    "DesignSettings",
    "RunSettings",
    "OutputSettings",
    "LevelSettings",
]

_TOP_KEYS = ("study", "frequency", "carrier", "units", "excitation", "load_cases", "parameters", "parameter_sets",
             "sampling", "run", "outputs", "levels")


class StudyError(InputError):
    """A study file with problems.

    Attributes
    ----------
    problems : list of str
        One ``"key.path: message"`` string per problem.
    path : pathlib.Path or None
        The study file (None for a study given as a dict or TOML text).
    """

    def __init__(self, problems, path=None):
        self.problems = list(problems)
        self.path = None if path is None else Path(path)
        where = f"study file {str(self.path)!r}" if self.path else "study"
        n = len(self.problems)
        head = f"{where}: {n} problem{'s' if n != 1 else ''}"
        super().__init__(head + "".join(f"\n  - {p}" for p in self.problems))


@dataclass(frozen=True, eq=False)
class Study(StudyIdentity):
    """A validated uncertainty study (``kind = "uq"``).

    Attributes
    ----------
    path : pathlib.Path or None
        The study file (absolute; None for a study given as a dict or TOML text).
    text : str
        Its TOML text (copied into the results folder; for a dict, the dict written as TOML).
    sha256 : str
        Hex SHA-256 of its bytes (UTF-8).
    info : StudyInfo
    frequency : FrequencySettings
    f_hz : numpy.ndarray, shape (n_freq,) [Hz]
        Analysis grid.
    carrier : CarrierSettings
        How the carrier was built (kind, source file, truncation, residual, provenance).
    system : CoupledSystem
        Nominal coupled system (carrier, units, excitation).
    space : ParameterSpace
        Uncertain parameters in column order (with groups when the file declares any).
    parameter_targets : dict
        Parameter name -> parsed :class:`impmob_uq.uq.apply.Target`, in column order.
    heritage : dict
        Parameter name -> :class:`impmob_uq.uq.heritage.HeritageFit` for heritage-fitted ones.
    seed : int
        ``[sampling] seed``.
    designs : dict
        ``"monte_carlo"`` / ``"sobol"`` / ``"morris"`` -> :class:`DesignSettings` (those given).
    run : RunSettings
    outputs : OutputSettings
    levels : LevelSettings
    notes : tuple of str
        Legal but noteworthy facts found while reading (shown by ``validate``).
    provenance : tuple of Provenance
        Where each input comes from (:mod:`impmob_uq.study.config_provenance`): the carrier and
        its data file, each unit, the excitation, each parameter block (``[[parameters]]`` first,
        then ``[[parameter_sets]]``) and each heritage file; kind ``"unstated"`` where the study
        file or data file does not say.
    """

    path: Path | None
    text: str
    sha256: str
    info: StudyInfo
    frequency: FrequencySettings
    f_hz: np.ndarray
    carrier: CarrierSettings
    system: CoupledSystem
    space: ParameterSpace
    parameter_targets: dict
    heritage: dict
    seed: int
    designs: dict
    run: RunSettings
    outputs: OutputSettings
    levels: LevelSettings
    notes: tuple[str, ...] = field(default=())
    provenance: tuple = field(default=())
    load_cases: tuple = field(default=())

    def for_load_case(self, name: str) -> "Study":
        """The study of one load case (``[[load_cases]]``): the same carrier, units, parameters,
        designs and seed, with that case's base input as the excitation. Its name is the
        case's name (the results sub-folder)."""
        case = next((c for c in self.load_cases if c.name == name), None)
        if case is None:
            raise InputError(f"load case {name!r}: not a load case of study {self.info.name!r}; expected one of "
                             f"{[c.name for c in self.load_cases]}")
        desc = f"{self.info.name}, load case {case.name}: base input along {case.direction}" + (
            f" ({case.description})" if case.description else "")
        return replace(self, info=replace(self.info, name=case.name, description=desc),
                       system=replace(self.system, excitation=case.excitation), load_cases=())

    @property
    def parameter_modes(self) -> tuple[str, ...]:
        """Mode of each parameter in column order (``factor``, ``value``, ``offset_db``)."""
        return tuple(p.mode for p in self.space.parameters)

    def bindings(self):
        """Parameter columns bound to their targets (:func:`impmob_uq.uq.apply.bind`)."""
        from ..uq.apply import bind

        return bind(self.system, self.space.names, [self.parameter_targets[n] for n in self.space.names],
                    self.parameter_modes)

    def expected_runs(self) -> dict[str, int]:
        """Model runs per design [-] (a Sobol' design with R randomized-QMC replicates runs R times)."""
        return {k: d.expected_rows(self.space) * (d.replicates if k == "sobol" else 1)
                for k, d in self.designs.items()}

    def describe(self) -> str:
        """A few lines for ``impmob-uq validate``."""
        units = ", ".join(f"{u.name} ({u.n_modes} mode{'s' if u.n_modes != 1 else ''})" for u in self.system.units)
        runs = ", ".join(f"{k} {d.method} n={d.n}: {r} runs{' (streamed)' if getattr(d, 'streamed', False) else ''}"
                         for (k, d), r in
                         zip(self.designs.items(), self.expected_runs().values()))
        lines = [
            f"study {self.info.name!r} ({self.file_name}, sha256 {self.sha256[:12]})",
            f"grid: {self.f_hz.size} {self.frequency.spacing} points "
            f"{self.frequency.min_hz:g}-{self.frequency.max_hz:g} Hz",
            f"carrier: {self.carrier.kind}, {self.carrier.n_modes} modes up to "
            f"{float(self.system.carrier.natural_frequency_hz.max()):.1f} Hz, "
            f"residual {'on' if self.carrier.use_residual else 'off'}",
            f"units: {units}",
            f"parameters: {self.space.dimension}"
            + ("" if self.space.groups is None else f" in {self.space.n_groups} groups"),
            f"designs: {runs}",
            f"provenance: {provenance_counts(self.provenance)}",
        ]
        if self.load_cases:
            lines.append("load cases: " + ", ".join(
                f"{c.name} (along {c.direction}, {c.spec.grms() * c.scale**0.5:.3g} grms)" for c in self.load_cases))
        return "\n".join(lines + [f"note: {n}" for n in self.notes])


# --------------------------------------------------------------------------- sources
@dataclass(frozen=True)
class _Source:
    """A study's text and parsed TOML, wherever it came from."""

    path: Path | None          # the file (absolute), None for a dict or TOML text
    text: str
    config: dict
    base_dir: Path             # relative data paths resolve here
    default_name: str | None   # the file's stem (a dict or TOML text has none)

    @property
    def sha256(self) -> str:
        return hashlib.sha256(self.text.encode("utf-8")).hexdigest()


def _read_file(path) -> tuple[Path, bytes, dict]:
    path = Path(path).expanduser()
    if not path.is_file():
        raise StudyError([f"{str(path)!r}: study file not found"], path)
    data = path.read_bytes()
    try:
        config = tomllib.loads(data.decode("utf-8"))
    except UnicodeDecodeError as exc:
        raise StudyError([f"not UTF-8 text ({exc})"], path) from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError([f"not valid TOML: {exc}"], path) from None
    return path.resolve(), data, config


def _looks_like_a_path(text: str) -> bool:
    return "\n" not in text and "=" not in text and "[" not in text


def _source(source, base_dir=None) -> _Source:
    """Read a study given as a file path, TOML text or dict (see :func:`load_study`)."""
    base = Path.cwd() if base_dir is None else Path(base_dir).expanduser().resolve()
    if isinstance(source, dict):
        text = dump_toml(source)
        return _Source(None, text, tomllib.loads(text), base, None)
    if isinstance(source, str) and not _looks_like_a_path(source):
        try:
            return _Source(None, source, tomllib.loads(source), base, None)
        except tomllib.TOMLDecodeError as exc:
            raise StudyError([f"not valid TOML: {exc}"]) from None
    if isinstance(source, (str, Path)):
        path = Path(source).expanduser()
        if not path.is_file():
            if isinstance(source, str):
                raise StudyError([f"{source!r} is neither an existing study file nor valid TOML text; expected "
                                  "a path to a .toml file, TOML text or a dict"], path)
            raise StudyError([f"{str(path)!r}: study file not found"], path)
        path, data, config = _read_file(path)
        return _Source(path, data.decode("utf-8"), config, path.parent if base_dir is None else base, path.stem)
    raise StudyError([f"study given as {describe_type(source)}; expected a path to a .toml file, TOML text or a "
                      "dict"])


def _kind_of(config: dict, problems: Problems) -> str | None:
    study = config.get("study", {})
    kind = study.get("kind", "uq") if isinstance(study, dict) else "uq"
    if kind not in STUDY_KINDS:
        problems.add("study.kind", f"{kind!r} is unknown; expected one of {list(STUDY_KINDS)}")
        return None
    return kind


# --------------------------------------------------------------------------- readers per kind
def _parse_uq(src: _Source, problems: Problems, kind: str) -> Study | None:
    root = Table(problems, "", src.config, _TOP_KEYS, base_dir=src.base_dir)
    info = read_info(root, src.default_name, "uq")
    freq = read_frequency(root)
    provenance: list = []
    cases = read_load_cases(root, freq, provenance)
    system, carrier_settings, unit_modes, notes = read_system(root, freq, provenance, cases)
    n_carrier = None if carrier_settings is None else carrier_settings.n_modes
    space, targets, heritage = read_parameters(root, system, unit_modes, n_carrier, provenance)
    seed, designs = read_sampling(root)
    run = read_run(root)
    outputs = read_outputs(root)
    levels = read_levels(root)
    if space is not None:
        for name, d in designs.items():
            if d.method in ("saltelli", "morris") and not space.is_independent:  # pragma: no cover
                problems.add(f"sampling.{name}", "needs independent parameters")
            try:
                d.expected_rows(space)
            except InputError as exc:
                problems.add(f"sampling.{name}", str(exc))
    if problems:
        return None
    freq, notes = freq.resolved(system, space, targets, notes)  # adaptive grid: its size and error as a note
    study = Study(
        path=src.path, text=src.text, sha256=src.sha256, info=info,
        frequency=freq, f_hz=freq.grid(system), carrier=carrier_settings, system=system, space=space,
        parameter_targets={n: targets[n] for n in space.names}, heritage=heritage, seed=seed,
        designs=designs, run=run, outputs=outputs, levels=levels, notes=tuple(notes),
        provenance=tuple(provenance), load_cases=tuple(cases or ()),
    )
    study.f_hz.setflags(write=False)
    return study


def _parse_two_dof(src: _Source, problems: Problems, kind: str) -> TwoDofStudy | None:
    root = Table(problems, "", src.config, ("study", "two_dof"), base_dir=src.base_dir)
    info = read_info(root, src.default_name, "two_dof")
    provenance: list = []
    settings = read_two_dof(root, provenance)
    if problems:
        return None
    return TwoDofStudy(path=src.path, text=src.text, sha256=src.sha256, info=info, settings=settings,
                       provenance=tuple(provenance))


def _parse_fe(src: _Source, problems: Problems, kind: str) -> FEValidationStudy | None:
    root = Table(problems, "", src.config, FE_KEYS, base_dir=src.base_dir)
    info = read_info(root, src.default_name, kind)
    fields = read_fe_validation(root)
    if problems:
        return None
    return FEValidationStudy(path=src.path, text=src.text, sha256=src.sha256, info=info, **fields)


_READERS = {"uq": _parse_uq, "two_dof": _parse_two_dof, "metop_panel_fe": _parse_fe, "fe_validation": _parse_fe}


def _parse(source, base_dir=None):
    src = _source(source, base_dir)
    problems = Problems()
    kind = _kind_of(src.config, problems)
    study = None if kind is None else _READERS[kind](src, problems, kind)
    return src, study, problems.items


def load_study(source, *, base_dir=None) -> Study | TwoDofStudy | FEValidationStudy:
    """Read and validate a study of any kind.

    Parameters
    ----------
    source : str, pathlib.Path or dict
        A path to a TOML study file; TOML text (a string that is not a path: it holds a
        newline, ``=`` or ``[``); or the study as a dict, with the same tables and keys as the
        file (``{"study": {"name": ...}, "frequency": {...}, "units": [{...}], ...}``). A study
        given as text or dict must name itself (``[study] name``); a file defaults to its stem.
    base_dir : str or pathlib.Path, optional
        Folder relative data paths (carrier files, PSD tables, heritage data) resolve against;
        default the study file's folder, or the current folder for a dict or TOML text.

    Returns
    -------
    Study or TwoDofStudy or FEValidationStudy
        By ``[study] kind``: ``"uq"`` (default), ``"two_dof"``, ``"metop_panel_fe"`` /
        ``"fe_validation"``. Every study object is frozen and has ``name``, ``kind``, ``path``
        (None without a file), ``text``, ``sha256``, ``info``, ``notes`` and ``describe()``.

    Raises
    ------
    StudyError
        Listing every problem found, each as ``"key.path: message"``; also for a string that is
        neither an existing file nor valid TOML.
    """
    src, study, problems = _parse(source, base_dir)
    if problems:
        raise StudyError(problems, src.path)
    return study


def validate_study(source, *, base_dir=None) -> list[str]:
    """Problems of a study of any kind as ``"key.path: message"`` strings (empty when it is valid)."""
    try:
        return _parse(source, base_dir)[2]
    except StudyError as exc:
        return list(exc.problems)


# --------------------------------------------------------------------------- dict -> TOML
_BARE_KEY = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(key) -> str:
    if not isinstance(key, str):
        raise StudyError([f"key {key!r}: {describe_type(key)}; expected string keys"])
    return key if _BARE_KEY.match(key) else json.dumps(key).replace("\x7f", "\\u007f")


def _is_table_array(value) -> bool:
    return isinstance(value, (list, tuple)) and len(value) > 0 and all(isinstance(v, dict) for v in value)


def _toml_value(value, where: str) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "true" if value else "false"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        x = float(value)
        return "nan" if math.isnan(x) else ("inf" if x > 0 else "-inf") if math.isinf(x) else repr(x)
    if isinstance(value, (str, Path)):
        return json.dumps(str(value)).replace("\x7f", "\\u007f")
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml_value(v, f"{where}[{i}]") for i, v in enumerate(value)) + "]"
    if isinstance(value, dict):
        return "{" + ", ".join(f"{_toml_key(k)} = {_toml_value(v, f'{where}.{k}')}" for k, v in value.items()) + "}"
    raise StudyError([f"{where}: {describe_type(value)} cannot be written as TOML; expected numbers, strings, "
                      "booleans, lists or tables"])


def _dump_table(table: dict, prefix: str, lines: list[str]) -> None:
    subs = []
    for k, v in table.items():
        key = _toml_key(k)
        if isinstance(v, dict) or _is_table_array(v):
            subs.append((key, v))
        else:
            lines.append(f"{key} = {_toml_value(v, prefix + key)}")
    for key, v in subs:
        if isinstance(v, dict):
            lines += ["", f"[{prefix}{key}]"]
            _dump_table(v, f"{prefix}{key}.", lines)
        else:
            for item in v:
                lines += ["", f"[[{prefix}{key}]]"]
                _dump_table(item, f"{prefix}{key}.", lines)


def dump_toml(config: dict) -> str:
    """A study given as a dict, written as TOML text (``tomllib.loads(dump_toml(d))`` gives ``d`` back).

    NumPy scalars and arrays are written as numbers and lists; lists of dicts become arrays of
    tables (``[[units]]``), dicts inside lists inline tables.
    """
    if not isinstance(config, dict):
        raise StudyError([f"study given as {describe_type(config)}; expected a dict"])
    lines: list[str] = []
    _dump_table(config, "", lines)
    return "\n".join(lines).lstrip("\n") + "\n"
