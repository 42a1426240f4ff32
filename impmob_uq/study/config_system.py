"""Study file -> nominal coupled system: ``[frequency]``, ``[carrier]``, ``[[units]]``, ``[excitation]``.

Each reader takes the root :class:`~impmob_uq.study.config_reader.Table`, records every problem
it finds and returns ``None`` for what it could not build; :func:`read_system` chains them.
The keys, units and defaults are documented in ``docs/study_file.md``.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import InputError
from ..model import DAMPING_MODELS, Carrier, CoupledSystem, EquipmentUnit, Excitation, Source
from ..physics.spectral import QUADRATURES
from .config_provenance import Provenance, file_row, modes_summary, source_rows
from .config_reader import MISSING, Problems, Table, suggest, unit_damping_ratios
from .config_fe_carrier import FE_CARRIER_KEYS, FE_CARRIER_KINDS, Conm2Anchor, check_anchor_mass, read_fe_carrier, \
    refuse_anchors
from .config_units import (ANCHOR_KEYS, UNIT_KIND_KEYS, UNIT_KINDS, read_unit_anchor, read_unit_kind, reject_kind_keys,
                           set_anchor_position)

__all__ = ["FrequencySettings", "CarrierSettings", "read_frequency", "read_system"]

CARRIER_KINDS = ("file", "plate", "table") + FE_CARRIER_KINDS
#: unit names: letters, digits, '_' and '-' (no dots: "unit:NAME.field" targets)
UNIT_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")

_FREQ_KEYS = ("min_hz", "max_hz", "points", "spacing", "tolerance", "band_tolerance", "pilot_samples", "check_samples",
              "placement", "quadrature", "refine_points")
_CARRIER_KEYS = ("kind", "file", "modes_file", "compliance_file", "mass_kg", "length_x_m", "length_y_m",
                 "first_frequency_hz", "bending_stiffness_nm", "damping", "q", "damping_model",
                 "max_frequency_hz", "use_residual", "damped_residual", "stiffness_damping_beta_s", "n_terms",
                 "direction", "points", "surface_spacing_m", "description", "source") + FE_CARRIER_KEYS
_POINT_KEYS = ("name", "position_m")
_UNIT_KEYS = ("kind", "name", "dof", "position_m", "total_mass_kg", "residual_mass_kg", "modes", "modes_file",
              "q", "damping", "description", "source") + UNIT_KIND_KEYS + ANCHOR_KEYS
_EXC_KEYS = ("direction", "spec", "start", "segments", "psd_file", "generic", "scale_db", "name",
             "forces", "coherence", "acoustic", "source")
_ACOUSTIC_KEYS = ("spl", "bands", "oaspl_db", "field", "sound_speed_m_s", "density_kg_m3", "blocking_factor",
                  "sides", "incidence_deg", "scale_db", "name", "source")
#: plate surface grid for acoustic loads: this many points per acoustic wavelength at the top
#: analysis frequency (joint-acceptance error about 0.3-0.6 %, tests/test_acoustic.py)
SURFACE_POINTS_PER_WAVELENGTH = 4.0
_FORCE_KEYS = ("name", "position_m", "spec", "start", "segments", "psd_file", "scale_db", "source")
_SEGMENT_KEYS = ("slope_db_oct", "level", "to_hz")
GENERIC_SPECS = ("gevs_qualification", "gevs_acceptance")


#: pilot rows of an adaptive grid: uniform draws of the parameter space with this seed (fixed,
#: so that the grid does not move with the study's seed)
PILOT_SEED = 20150315
#: default pilot samples of an adaptive grid (besides the nominal)
PILOT_SAMPLES = 16
#: default held-out check samples of an adaptive grid (seed PILOT_SEED + 1)
CHECK_SAMPLES = 16
PLACEMENTS = ("auto", "peaks", "log")


def _draws(system, space, targets, k, seed):
    """Batched system of ``k`` uniform draws of ``space`` (``targets``: name -> target), or None."""
    if space is None or targets is None or int(k) == 0 or space.dimension == 0:
        return None
    from ..uq.apply import apply_samples, bind

    bindings = bind(system, space.names, [targets[n] for n in space.names], [p.mode for p in space.parameters])
    unit = np.random.default_rng(seed).random((int(k), space.dimension))
    return apply_samples(system, bindings, space.transform(unit))[0]


@dataclass(frozen=True)
class FrequencySettings:
    """Analysis grid ``[frequency]``.

    Attributes
    ----------
    min_hz, max_hz : float [Hz]
    points : int
        Grid points (log, linear); the most points of an adaptive grid.
    spacing : {"log", "linear", "adaptive"}
    tolerance : float or None
        Adaptive grid: relative tolerance on every channel's rms (default 1e-3).
    band_tolerance : float or None
        Adaptive grid: tolerance on the third-octave band mean squares (default: estimated and
        reported, not bound).
    pilot_samples : int or None
        Adaptive grid: samples of the parameter space (uniform draws, seed :data:`PILOT_SEED`)
        whose responses must meet the tolerance besides the nominal's (default 16).
    check_samples : int or None
        Adaptive grid: other draws (seed ``PILOT_SEED + 1``), held out: their rms errors on the
        chosen grid are reported, an out-of-sample estimate (default 16).
    placement : str or None
        Adaptive grid: ``"auto"`` (default: the smaller of the two), ``"peaks"`` or ``"log"``
        (:mod:`impmob_uq.physics.grid`).
    quadrature : str
        Rule of the rms and band mean squares of computed spectra on the grid: ``"trapezoid"``
        (default) or ``"peak"``, the peak-corrected trapezoid rule
        (:func:`impmob_uq.physics.spectral.peak_corrections`); an adaptive grid is sized with it.
    refine_points : int
        Points of each sample's own (per-sample refinement of its rms, :mod:`impmob_uq.physics.refine`):
        the rms of every sample is computed on the union of the grid and its own points; 0 (default)
        is off. Band mean squares and PSDs stay on the grid.
    result : AdaptiveGrid or None
        The adaptive grid once resolved (:meth:`resolved`).
    """

    min_hz: float
    max_hz: float
    points: int
    spacing: str = "log"
    tolerance: float | None = None
    band_tolerance: float | None = None
    pilot_samples: int | None = None
    placement: str | None = None
    check_samples: int | None = None
    quadrature: str = "trapezoid"
    result: object = field(default=None, compare=False, repr=False)
    refine_points: int = 0

    def pilot(self, system, space=None, targets=None):
        """The pilot's batched system (:func:`impmob_uq.uq.apply.apply_samples` of
        ``pilot_samples`` uniform draws of ``space``), or None (no space, no parameters, or
        ``pilot_samples = 0``). ``targets``: parameter name -> target string."""
        return _draws(system, space, targets, PILOT_SAMPLES if self.pilot_samples is None else self.pilot_samples,
                      PILOT_SEED)

    def check(self, system, space=None, targets=None):
        """The held-out check samples' batched system (``check_samples`` uniform draws, seed
        ``PILOT_SEED + 1``), or None."""
        return _draws(system, space, targets, CHECK_SAMPLES if self.check_samples is None else self.check_samples,
                      PILOT_SEED + 1)

    def adaptive(self, system, space=None, targets=None):
        """The adaptive grid (:func:`impmob_uq.solver.adaptive_frequency_grid`) of the nominal
        ``system`` and the pilot samples of ``space`` (:meth:`pilot`); warns when it misses the
        tolerance within ``points``. Returns :class:`~impmob_uq.physics.grid.AdaptiveGrid`."""
        import warnings

        from ..solver import adaptive_frequency_grid

        g = adaptive_frequency_grid(system, self.min_hz, self.max_hz, tolerance=self.tolerance,
                                    samples=self.pilot(system, space, targets),
                                    check_samples=self.check(system, space, targets), max_points=self.points,
                                    reference_points=max(12000, 4 * self.points), band_tolerance=self.band_tolerance,
                                    placement=self.placement or "auto", quadrature=self.quadrature)
        if not g.converged:
            warnings.warn(f"frequency: the adaptive grid of {g.f_hz.size} points (frequency.points) misses the "
                          f"tolerance (rms {g.rms_error:.1e}, bands {g.band_error:.1e}); raise frequency.points",
                          UserWarning, stacklevel=2)
        return g

    def resolved(self, system, space=None, targets=None, notes=()):
        """``(settings, notes)``: for spacing "adaptive", these settings holding the adaptive grid
        (``result``; :meth:`grid` returns it) and ``notes`` with a note of its size and error
        estimates; else ``(self, notes)``."""
        if self.spacing != "adaptive":
            return self, tuple(notes)
        g = self.adaptive(system, space, targets)
        return replace(self, result=g), tuple(notes) + (self.describe_grid(g),)

    def describe_grid(self, g) -> str:
        """A note on the adaptive grid ``g``: its size and error estimates."""
        k = g.n_rows - 1
        pilot = (f"the nominal and {k} pilot samples (a sample of the design exceeds their largest error with "
                 f"probability about 1/{k + 1})") if k else "the nominal"
        bound = "bound" if self.band_tolerance is not None else "estimated, not bound"
        held = "" if not g.check_rms_errors.size else (
            f"; {g.check_rms_errors.size} held-out samples: largest rms error {g.check_rms_error:.1e}, "
            f"{int(np.sum(g.check_rms_errors > g.rms_error))} above the pilot's")
        return (f"frequency: adaptive grid of {g.f_hz.size} points ({g.placement}; at most {self.points}) "
                f"{'meets' if g.converged else 'MISSES'} the rms tolerance "
                f"{self.tolerance if self.tolerance is not None else 1e-3:g}: largest rms error {g.rms_error:.1e} "
                f"over the output channels of {pilot}, against a {g.reference_points}-point reference grid; "
                f"third-octave band mean squares within {g.band_error:.1e} (of the larger of the band and 1 % of "
                f"the channel's total; {bound}){held}")

    def grid(self, system, space=None, targets=None) -> np.ndarray:
        """The grid [Hz] for ``system``: :attr:`f_hz`, or the adaptive grid (the resolved one, else
        :meth:`adaptive`)."""
        if self.spacing != "adaptive":
            return self.f_hz
        if self.result is not None:
            return self.result.f_hz
        return self.adaptive(system, space, targets).f_hz

    @property
    def f_hz(self) -> np.ndarray:
        """The grid [Hz], shape (points,) (log and linear spacing; adaptive: :meth:`grid`)."""
        if self.spacing == "adaptive":
            raise InputError("frequency.spacing = 'adaptive': the grid depends on the system; use grid(system)")
        if self.spacing == "log":
            return np.geomspace(self.min_hz, self.max_hz, self.points)
        return np.linspace(self.min_hz, self.max_hz, self.points)


@dataclass(frozen=True)
class CarrierSettings:
    """How the carrier was built (``[carrier]``), for the manifest and the report.

    Attributes
    ----------
    kind : {"file", "plate", "table"}
    source : pathlib.Path or None
        Carrier file or modal table read (None for a plate).
    max_frequency_hz : float or None [Hz]
        Modes above it were dropped (None: all modes of the source kept).
    use_residual : bool
        Static residual of the truncated modes (Eq. 19-20) on.
    n_modes : int
        Carrier modes retained.
    metadata : dict
        Provenance metadata of a carrier file; the plate's properties for a plate.
    damped_residual : bool
        The residual carries the damping of the carrier's damping model (``[carrier]
        damped_residual``, resolved: on by default for hysteretic carriers and for a viscous
        carrier with ``stiffness_damping_beta_s``).
    """

    kind: str
    source: Path | None
    max_frequency_hz: float | None
    use_residual: bool
    n_modes: int
    metadata: dict
    damped_residual: bool = False


@dataclass
class _UnitSpec:
    name: str
    dof: str
    position: list[float] | None
    path: str
    modes: list[tuple[float, float, float]] | None
    total_mass_kg: float | None
    residual_mass_kg: float | None
    #: a unit of another kind (config_units.read_unit_kind): has .name, .path, .n_modes, .dofs,
    #: .points [(dof label, [x, y] m)] for a plate carrier, and .build(carrier) -> unit
    builder: object | None = None
    #: the CONM2 of a Nastran deck carrier the unit stands for (``conm2 = <eid>``), or None
    conm2: int | None = None


# --------------------------------------------------------------------------- frequency
def read_frequency(root: Table) -> FrequencySettings | None:
    t = root.table("frequency", _FREQ_KEYS)
    if t is None:
        return None
    fmin = t.number("min_hz", unit="Hz", gt=0)
    fmax = t.number("max_hz", unit="Hz", gt=0)
    n = t.integer("points", ge=2, le=200_000)
    spacing = t.string("spacing", "log", choices=("log", "linear", "adaptive"))
    tol = t.number("tolerance", None, gt=0, lt=0.5)
    band_tol = t.number("band_tolerance", None, gt=0, lt=1)
    pilot = t.integer("pilot_samples", None, ge=0, le=1000)
    check = t.integer("check_samples", None, ge=0, le=1000)
    placement = t.string("placement", None, choices=PLACEMENTS)
    quadrature = t.string("quadrature", "trapezoid", choices=QUADRATURES)
    refine = t.integer("refine_points", 0, ge=0, le=100_000)
    for key, value in (("tolerance", tol), ("band_tolerance", band_tol), ("pilot_samples", pilot),
                       ("check_samples", check), ("placement", placement)):
        if value is not None and spacing != "adaptive":
            t.add(key, f"{value!r} is for spacing = 'adaptive' only; spacing is {spacing!r}")
    if fmin is not None and fmax is not None and fmin >= fmax:
        t.add("max_hz", f"{fmax:g} Hz is not above min_hz = {fmin:g} Hz; expected min_hz < max_hz")
        return None
    if None in (fmin, fmax, n, spacing):
        return None
    return FrequencySettings(fmin, fmax, n, spacing, tol, band_tol, pilot, placement, check, quadrature,
                             refine_points=0 if refine is None else refine)


# --------------------------------------------------------------------------- units
def _read_modes_csv(t: Table, path: Path) -> tuple[list[float], list[float], list[float] | None] | None:
    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        t.add("modes_file", f"{path.name!r} does not read as CSV ({exc})")
        return None
    df.columns = [str(c).strip() for c in df.columns]
    cols = ("frequency_hz", "effective_mass_kg")
    missing = [c for c in cols if c not in df.columns]
    if missing:
        t.add("modes_file", f"{path.name!r} lacks column(s) {missing}; columns are {list(df.columns)}, expected "
              "frequency_hz, effective_mass_kg and optionally q or damping")
        return None
    try:
        arr = df.apply(pd.to_numeric, errors="raise").to_numpy(dtype=float)
    except (ValueError, TypeError):
        t.add("modes_file", f"{path.name!r} holds non-numeric cells; expected numbers in every column")
        return None
    if len(df) == 0 or not np.all(np.isfinite(arr)):
        t.add("modes_file", f"{path.name!r} is empty or has blank/non-finite cells; expected one row per mode")
        return None
    f = df["frequency_hz"].astype(float).tolist()
    m = df["effective_mass_kg"].astype(float).tolist()
    zeta = None
    if "q" in df.columns:
        zeta = [0.5 / q if q > 0 else -1.0 for q in df["q"].astype(float)]
    elif "damping" in df.columns:
        zeta = df["damping"].astype(float).tolist()
    if zeta is not None and any(z <= 0 for z in zeta):
        t.add("modes_file", f"{path.name!r}: q or damping must be > 0 in every row")
        return None
    return f, m, zeta


def _read_unit(t: Table, plate: bool, names_seen: set[str]) -> _UnitSpec | None:
    name = t.string("name")
    if name is not None:
        if not UNIT_NAME_RE.match(name):
            t.add("name", f"{name!r}: expected letters, digits, '_' or '-' only, starting with a letter "
                  "(the name appears in targets 'unit:NAME.field' and parameter names)")
            name = None
        elif name in names_seen:
            t.add("name", f"{name!r} is used by another unit; expected unique unit names")
            name = None
        else:
            names_seen.add(name)
    kind = t.string("kind", "modes", choices=UNIT_KINDS)
    anchor = read_unit_anchor(t)  # conm2 = <eid>: the CONM2 of a Nastran deck carrier the unit stands for
    if kind is None:
        return None
    if kind != "modes":
        builder = read_unit_kind(t, kind, name, plate)
        if name is None:
            return None
        return _UnitSpec(name, None, None, t.path, None, None, None, builder, anchor)
    reject_kind_keys(t)  # keys of the other kinds (config_units)
    dof = t.string("dof", f"{name}.z" if name else None)
    position = None
    if plate:
        position = t.number_list("position_m", unit="m", length=2, ge=0)
    elif t.has("position_m"):  # documentation only for file and table carriers
        t.number_list("position_m", unit="m", length=2, ge=0)
    total = t.number("total_mass_kg", None, unit="kg", gt=0)
    resid = t.number("residual_mass_kg", None, unit="kg", ge=0)

    source = t.exclusive(("modes", "modes_file"), what=" (the unit's fixed-interface modes)")
    freqs = masses = zeta = None
    if source == "modes":
        rows = t.raw("modes")
        if not isinstance(rows, list) or not rows:
            t.add("modes", "expected a non-empty list of [frequency_hz, effective_mass_kg] pairs")
        else:
            freqs, masses, ok = [], [], True
            for i, row in enumerate(rows):
                where = f"{t.key('modes')}[{i}]"
                if (not isinstance(row, list) or len(row) != 2
                        or any(isinstance(v, bool) or not isinstance(v, (int, float)) for v in row)):
                    t.problems.add(where, f"{row!r}; expected a pair [frequency_hz, effective_mass_kg] of numbers")
                    ok = False
                    continue
                f, m = float(row[0]), float(row[1])
                if not (np.isfinite(f) and f > 0):
                    t.problems.add(where, f"frequency {f:g} Hz; expected a frequency > 0 Hz")
                    ok = False
                if not (np.isfinite(m) and m > 0):
                    t.problems.add(where, f"effective mass {m:g} kg; expected a mass > 0 kg")
                    ok = False
                freqs.append(f)
                masses.append(m)
            if not ok:
                freqs = masses = None
    elif source == "modes_file":
        path = t.file("modes_file", what="unit modal table")
        if path is not None:
            got = _read_modes_csv(t, path)
            if got is not None:
                freqs, masses, zeta = got
    if freqs is not None:
        if zeta is None or t.has("q") or t.has("damping"):
            zeta = unit_damping_ratios(t, len(freqs), required=zeta is None)
        if total is not None and sum(masses) > total * (1 + 1e-9):
            t.add("total_mass_kg", f"{total:g} kg is less than the sum of the effective masses "
                  f"{sum(masses):.6g} kg; expected total_mass_kg >= sum of effective masses")
            total = None
    if name is None:
        return None
    modes = None if None in (dof, freqs, zeta) or (plate and position is None) else list(zip(freqs, masses, zeta))
    return _UnitSpec(name, dof, position, t.path, modes, total, resid, conm2=anchor)


def unit_anchors(specs) -> list[Conm2Anchor]:
    """The units that name a CONM2 (``conm2 = <eid>``), with their carrier DOF labels."""
    return [Conm2Anchor(s.name, s.path, s.conm2, tuple(s.builder.dofs if s.builder is not None else [s.dof]))
            for s in specs if s.conm2 is not None and (s.builder is not None or s.dof is not None)]


# --------------------------------------------------------------------------- carrier
def _carrier_damping(t: Table, model: str, default: float | None):
    key = t.exclusive(("damping", "q"), required=False)
    if key is None:
        return default
    v = t.number(key, gt=0)
    if v is None:
        return None
    if key == "damping":
        return v
    return 0.5 / v if model == "viscous" else 1.0 / v


def _plate_carrier(t: Table, units: list[_UnitSpec], points: list[tuple[str, list[float]]],
                   forces: list[tuple[str, list[float]]], fmax_default: float | None, complete: bool,
                   surface_spacing: float | None = None):
    from ..carriers.plate import SimplySupportedPlate

    a = t.number("length_x_m", unit="m", gt=0)
    b = t.number("length_y_m", unit="m", gt=0)
    mass = t.number("mass_kg", unit="kg", gt=0)
    stiff_key = t.exclusive(("first_frequency_hz", "bending_stiffness_nm"),
                            what=" (the plate's stiffness)")
    stiff = None
    if stiff_key == "first_frequency_hz":
        stiff = t.number(stiff_key, unit="Hz", gt=0)
    elif stiff_key == "bending_stiffness_nm":
        stiff = t.number(stiff_key, unit="N m", gt=0)
    model = t.string("damping_model", "viscous", choices=DAMPING_MODELS)
    damping = _carrier_damping(t, model or "viscous", 0.02)
    max_f = t.number("max_frequency_hz", MISSING if fmax_default is None else 3.0 * fmax_default,
                     unit="Hz", gt=0)
    n_terms = t.integer("n_terms", 400, ge=10, le=5000)
    spacing = t.number("surface_spacing_m", surface_spacing, unit="m", gt=0)
    if spacing is not None and a and b and (a / spacing) * (b / spacing) > 20000:
        t.add("surface_spacing_m", f"{spacing:g} m gives {int((a / spacing) * (b / spacing))} surface points; "
              "expected at most 20000 (the joint acceptances cost grows as the square)")
        return None, {}
    if None in (a, b, mass, stiff, model, damping, max_f, n_terms) or not complete:
        return None, {}
    unit_points = [(u.path, pt) for u in units
                   for pt in (u.builder.points if u.builder is not None else [(u.dof, u.position)])]
    labels = [pt[0] for _, pt in unit_points] + [p[0] for p in points]
    xy = [pt[1] for _, pt in unit_points] + [p[1] for p in points]
    dupes = sorted({d for d in labels if labels.count(d) > 1})
    if dupes:
        t.problems.add("units", f"interface DOF labels {dupes} are used twice on the plate; expected one label "
                       "per point (give each unit its own dof)")
        return None, {}
    if not labels:
        t.add(None, "a plate carrier needs at least one unit (or carrier.points) to place its DOFs")
        return None, {}
    ok = True
    for (lab, (x, y)), path in zip(zip(labels, xy), [p for p, _ in unit_points] + ["carrier.points"] * len(points)):
        if not (0 <= x <= a and 0 <= y <= b) if a and b else False:
            t.problems.add(f"{path}.position_m", f"[{x:g}, {y:g}] m lies outside the plate "
                           f"[0, {a:g}] x [0, {b:g}] m")
            ok = False
    for name, (x, y) in forces:
        if not (0 <= x <= a and 0 <= y <= b):
            t.problems.add("excitation.forces.position_m", f"force {name!r} at [{x:g}, {y:g}] m lies outside the "
                           f"plate [0, {a:g}] x [0, {b:g}] m")
            ok = False
    if not ok:
        return None, {}
    try:
        if stiff_key == "first_frequency_hz":
            plate = SimplySupportedPlate.from_first_frequency(a, b, mass, stiff)
        else:
            plate = SimplySupportedPlate(a, b, mass, stiff)
        carrier = plate.carrier(xy, labels, max_frequency_hz=max_f, damping=damping, damping_model=model,
                                n_terms=n_terms,
                                surface_grid=None if spacing is None else plate.surface_grid(spacing))
        if forces:
            m, n = plate.mode_indices(max_f)
            carrier = replace(carrier, force_shapes=plate.shapes(m, n, [f[1] for f in forces]),
                              force_labels=tuple(f[0] for f in forces))
    except InputError as exc:
        t.add(None, str(exc))
        return None, {}
    meta = {"length_x_m": a, "length_y_m": b, "mass_kg": mass,
            "bending_stiffness_nm": plate.bending_stiffness_nm,
            "first_frequency_hz": float(plate.frequency_hz(1, 1)), "damping": damping,
            "damping_model": model, "compliance_terms": n_terms}
    if carrier.surface is not None:
        meta["surface_points"] = carrier.surface.n_points
    return carrier, meta


def _table_carrier(t: Table):
    path = t.file("modes_file", what="carrier modal table")
    mass = t.number("mass_kg", unit="kg", gt=0)
    model = t.string("damping_model", "viscous", choices=DAMPING_MODELS)
    direction = t.string("direction", "z")
    comp_path = t.file("compliance_file", None, what="carrier compliance table")
    if None in (path, mass, model, direction):
        return None, {}
    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        t.add("modes_file", f"{path.name!r} does not read as CSV ({exc})")
        return None, {}
    df.columns = [str(c).strip() for c in df.columns]
    pcol = f"participation_{direction}"
    need = [c for c in ("frequency_hz", pcol) if c not in df.columns]
    dofs = [c for c in df.columns if c not in ("frequency_hz", "damping", pcol, "mode")]
    if need or not dofs:
        t.add("modes_file", f"{path.name!r} has columns {list(df.columns)}; expected frequency_hz, "
              f"{pcol}, optionally damping, and one column per interface DOF label")
        return None, {}
    try:
        num = df.apply(pd.to_numeric, errors="raise")
    except (ValueError, TypeError):
        t.add("modes_file", f"{path.name!r} holds non-numeric cells; expected numbers")
        return None, {}
    if len(num) == 0 or not np.all(np.isfinite(num.to_numpy(dtype=float))):
        t.add("modes_file", f"{path.name!r} is empty or has blank cells; expected one full row per mode")
        return None, {}
    damping = num["damping"].to_numpy(float) if "damping" in num.columns else None
    override = _carrier_damping(t, model, None)
    if override is not None:
        damping = np.full(len(num), override)
    if damping is None:
        t.add("damping", f"{path.name!r} has no damping column; give carrier.damping or carrier.q")
        return None, {}
    compliance = None
    if comp_path is not None:
        try:
            g = pd.read_csv(comp_path, comment="#", index_col=0, skipinitialspace=True)
            g.columns = [str(c).strip() for c in g.columns]
            g.index = [str(i).strip() for i in g.index]
            compliance = g.loc[dofs, dofs].to_numpy(dtype=float)
        except KeyError:
            t.add("compliance_file", f"{comp_path.name!r} must be a square table labelled with the DOFs {dofs}")
            return None, {}
        except (ValueError, TypeError, pd.errors.ParserError) as exc:
            t.add("compliance_file", f"{comp_path.name!r} does not read as a numeric square table ({exc})")
            return None, {}
    try:
        carrier = Carrier(
            natural_frequency_hz=num["frequency_hz"].to_numpy(float), damping=damping,
            mode_shapes=num[dofs].to_numpy(float), participation=num[pcol].to_numpy(float)[:, None],
            rigid_shapes=np.ones((1, len(dofs))), mass_kg=mass, damping_model=model,
            static_compliance=compliance, dof_labels=tuple(dofs), direction_labels=(direction,))
    except InputError as exc:
        t.add("modes_file", str(exc))
        return None, {}
    return carrier, {"_source": path, "modes_file": path.name,
                     "compliance_file": None if comp_path is None else comp_path.name}


def _file_carrier(t: Table):
    from ..io.carrier_file import read_carrier

    path = t.file("file", what="carrier file")
    model = t.string("damping_model", None, choices=DAMPING_MODELS)
    if path is None:
        return None, {}
    try:
        carrier, meta = read_carrier(path)
    except InputError as exc:
        t.add("file", str(exc))
        return None, {}
    if model is not None and model != carrier.damping_model:
        carrier = replace(carrier, damping_model=model)
    override = _carrier_damping(t, carrier.damping_model, None)
    if override is not None:
        carrier = replace(carrier, damping=np.full(carrier.n_modes, override))
    return carrier, {**meta, "_source": path}


def _read_points(t: Table) -> list[tuple[str, list[float]]]:
    out = []
    for p in t.tables("points", _POINT_KEYS):
        name = p.string("name")
        xy = p.number_list("position_m", unit="m", length=2, ge=0)
        if name is not None and xy is not None:
            out.append((name, xy))
    return out


# --------------------------------------------------------------------------- excitation
def _read_spectrum(t: Table, unit: str, what: str, *, required: bool):
    """A BreakpointSpec from ``spec`` pairs, ``start`` + ``segments``, ``psd_file`` or ``generic``."""
    from ..levels.spec import BreakpointSpec, gevs_component_acceptance, gevs_component_qualification

    keys = ("spec", "start", "psd_file") + (("generic",) if "generic" in t.allowed else ())
    key = t.exclusive(keys, required=required, what=f" ({what})")
    if t.has("segments") and key != "start":
        t.add("segments", "only used with 'start' (a start point then slopes and levels)")
    if key is None:
        return None
    name = t.raw("name", "") if isinstance(t.raw("name", ""), str) else ""
    try:
        if key == "spec":
            rows = t.raw("spec")
            if (not isinstance(rows, list) or len(rows) < 2 or not all(
                    isinstance(r, list) and len(r) == 2
                    and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in r) for r in rows)):
                t.add("spec", f"expected at least 2 breakpoints [frequency_hz, asd {unit}], e.g. "
                      "[[20, 0.01], [2000, 0.01]]")
                return None
            return BreakpointSpec.from_pairs(rows, unit=unit, name=name)
        if key == "start":
            start = t.number_list("start", length=2, gt=0)
            segs = []
            seg_tables = t.tables("segments", _SEGMENT_KEYS, required=True)
            for s in seg_tables:
                kind = s.exclusive(("slope_db_oct", "level"))
                to = s.number("to_hz", unit="Hz", gt=0)
                val = None
                if kind == "slope_db_oct":
                    val = s.number(kind, unit="dB/oct")
                elif kind == "level":
                    val = s.number(kind, unit=unit, gt=0)
                if kind is None or val is None or to is None:
                    return None
                segs.append(("slope" if kind == "slope_db_oct" else "level", val, to))
            if start is None or not segs or len(segs) != len(t.raw("segments") or []):
                return None
            return BreakpointSpec.from_slopes(start, segs, unit=unit, name=name)
        if key == "psd_file":
            path = t.file("psd_file", what="PSD file")
            if path is None:
                return None
            df = pd.read_csv(path, comment="#", skipinitialspace=True)
            if df.shape[1] < 2 or "frequency_hz" not in [str(c).strip() for c in df.columns]:
                t.add("psd_file", f"{path.name!r} has columns {list(df.columns)}; expected frequency_hz and "
                      f"an ASD column [{unit}]")
                return None
            df.columns = [str(c).strip() for c in df.columns]
            other = [c for c in df.columns if c != "frequency_hz"][0]
            return BreakpointSpec(pd.to_numeric(df["frequency_hz"]).to_numpy(float),
                                  pd.to_numeric(df[other]).to_numpy(float), unit=unit, name=name or path.stem)
        generic = t.string("generic", choices=GENERIC_SPECS)
        if generic is None:
            return None
        return gevs_component_qualification() if generic == "gevs_qualification" else gevs_component_acceptance()
    except InputError as exc:
        t.add(key, f"{exc}")
    except (ValueError, TypeError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        t.add(key, f"does not read as a spectrum ({exc})")
    return None


def _covers(t: Table, key: str, spec, freq: FrequencySettings | None) -> bool:
    if spec is None or freq is None:
        return spec is not None
    lo, hi = float(spec.frequency_hz[0]), float(spec.frequency_hz[-1])
    if freq.min_hz < lo * (1 - 1e-12) or freq.max_hz > hi * (1 + 1e-12):
        t.add(key, f"the spectrum covers {lo:g}-{hi:g} Hz but the analysis grid runs {freq.min_hz:g}-"
              f"{freq.max_hz:g} Hz; expected a spectrum covering [frequency] (extend it or narrow the grid)")
        return False
    return True


def _resolved(t: Table, text) -> Path:
    path = Path(str(text)).expanduser()
    return path if path.is_absolute() else (t.base_dir / path).resolve()


def _spectrum_rows(t: Table, label: str, spec, rows: list) -> None:
    """Provenance of one excitation source (and of its PSD file)."""
    name = t.raw("name", "")
    summary = "" if spec is None else f"{spec.frequency_hz[0]:g}-{spec.frequency_hz[-1]:g} Hz, " \
        f"{spec.grms():.3g} {spec.unit.split('^')[0]} rms"
    if isinstance(name, str) and name:
        summary = f"{name} ({summary})" if summary else name
    if t.has("generic"):
        summary = f"{t.raw('generic')} ({summary})"
    rows += source_rows(t, label, summary)
    if t.has("psd_file") and isinstance(t.raw("psd_file"), str):
        rows.append(file_row(f"{label} PSD file", t.raw("psd_file"), _resolved(t, t.raw("psd_file"))))


def _read_acoustic(t: Table, freq: FrequencySettings | None):
    """``[excitation.acoustic]`` -> (SplTable, AcousticField, scale) or None (problems recorded)."""
    from ..physics.acoustic import BAND_KINDS, FIELD_MODELS, AcousticField, SplTable

    kind = t.string("bands", "third_octave", choices=tuple(BAND_KINDS))
    model = t.string("field", "diffuse", choices=FIELD_MODELS)
    c = t.number("sound_speed_m_s", 343.0, unit="m/s", gt=0)
    rho = t.number("density_kg_m3", 1.204, unit="kg/m^3", gt=0)
    blocking = t.number("blocking_factor", 1.0, ge=0)
    sides = t.integer("sides", 1, ge=1, le=2)
    inc = t.number_list("incidence_deg", [0.0, 0.0], unit="deg", length=2)
    scale = t.number("scale_db", 0.0, unit="dB")
    want = t.number("oaspl_db", None, unit="dB")
    name = t.string("name", "")
    if model == "diffuse" and t.has("incidence_deg"):
        t.add("incidence_deg", "only used with field = 'plane_wave'")
    rows = t.raw("spl", None)
    spl = None
    if rows is None:
        t.add("spl", "missing; expected the band levels [[centre_hz, spl_db], ...] (dB re 20 uPa)")
    elif (not isinstance(rows, list) or not rows or not all(
            isinstance(r, list) and len(r) == 2
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in r) for r in rows)):
        t.add("spl", "expected band levels [[centre_hz, spl_db], ...], e.g. [[31.5, 125.0], [63, 130.0]]")
    elif kind is not None:
        try:
            spl = SplTable([r[0] for r in rows], [r[1] for r in rows], kind, name or "")
        except InputError as exc:
            t.add("spl", str(exc))
    if spl is not None and want is not None and abs(spl.oaspl_db - want) > 0.5:
        t.add("oaspl_db", f"{want:g} dB given, but the bands sum to {spl.oaspl_db:.2f} dB; expected the two to "
              "agree within 0.5 dB (check the table and its band kind)")
        spl = None
    if spl is not None and freq is not None:
        lo, hi = spl.frequency_hz
        if freq.min_hz < lo * (1 - 1e-12) or freq.max_hz > hi * (1 + 1e-12):
            t.add("spl", f"the bands cover {lo:.4g}-{hi:.4g} Hz but the analysis grid runs {freq.min_hz:g}-"
                  f"{freq.max_hz:g} Hz; expected bands covering [frequency]")
            spl = None
    if spl is None or None in (model, c, rho, blocking, sides, inc, scale, name):
        return None
    try:
        fld = AcousticField(model, c, rho, blocking, sides, tuple(inc))
    except InputError as exc:
        t.add(None, str(exc))
        return None
    return spl, fld, 10.0 ** (scale / 10.0)


def _read_excitation(root: Table, freq, carrier_directions, rows: list | None = None):
    rows = [] if rows is None else rows
    t = root.table("excitation", _EXC_KEYS)
    if t is None:
        return None, []
    force_tables = t.tables("forces", _FORCE_KEYS)
    has_base = any(t.has(k) for k in ("spec", "start", "psd_file", "generic"))
    sources, ok = [], True
    if t.has("acoustic"):
        at = t.table("acoustic", _ACOUSTIC_KEYS)
        got = None if at is None else _read_acoustic(at, freq)
        if got is None:
            ok = False
        else:
            sources.append(("acoustic", "surface", got[0], got[2], got[1]))
            field = at.raw("field", "diffuse")
            rows += source_rows(at, "excitation acoustic", f"SPL table, {field} field")
    if has_base or (not force_tables and not t.has("acoustic")):
        direction = t.string("direction", "z")
        spec = _read_spectrum(t, "g^2/Hz", "the base-acceleration spectrum [g^2/Hz]", required=True)
        scale = t.number("scale_db", 0.0, unit="dB")
        key = next((k for k in ("spec", "start", "psd_file", "generic") if t.has(k)), "spec")
        if carrier_directions is not None and direction is not None and direction not in carrier_directions:
            hint = suggest(direction, carrier_directions)
            t.add("direction", f"{direction!r} is not a base direction of the carrier{hint}; "
                  f"expected one of {list(carrier_directions)}")
            ok = False
        if not _covers(t, key, spec, freq) or direction is None or scale is None:
            ok = False
        else:
            sources.append(("base", direction, spec, 10.0 ** (scale / 10.0), None))
        _spectrum_rows(t, "excitation", spec, rows)
    forces = []
    for ft in force_tables:
        name = ft.string("name")
        pos = ft.number_list("position_m", None, unit="m", length=2, ge=0)
        spec = _read_spectrum(ft, "N^2/Hz", "the force spectrum [N^2/Hz]", required=True)
        scale = ft.number("scale_db", 0.0, unit="dB")
        key = next((k for k in ("spec", "start", "psd_file") if ft.has(k)), "spec")
        _spectrum_rows(ft, f"excitation force {name}", spec, rows)
        if not _covers(ft, key, spec, freq) or None in (name, scale):
            ok = False
            continue
        sources.append(("force", name, spec, 10.0 ** (scale / 10.0), None))
        forces.append((name, pos, ft.path))
    coherence = None
    if t.has("coherence") and t.has("acoustic"):
        t.add("coherence", "not with an acoustic source (the acoustic field is uncorrelated with the base and "
              "force inputs); give the coherence of base and forces in a study without [excitation.acoustic]")
        ok = False
    elif t.has("coherence"):
        rows = t.raw("coherence")
        n = len(sources)
        try:
            coherence = np.array(rows, dtype=float)
            if coherence.shape != (n, n):
                t.add("coherence", f"shape {coherence.shape}; expected ({n}, {n}) over the sources "
                      "(base first, then the forces in file order)")
                ok = False
        except (TypeError, ValueError):
            t.add("coherence", "expected a square matrix of numbers")
            ok = False
    return (sources, coherence, forces) if ok else None, forces


# --------------------------------------------------------------------------- provenance
def _carrier_rows(ct: Table, kind: str, carrier, meta: dict) -> list[Provenance]:
    """The carrier's row(s) and its data files' rows."""
    if kind == "plate":
        summary = "plate" if not meta else (
            f"plate {meta['length_x_m']:g} x {meta['length_y_m']:g} m, {meta['mass_kg']:g} kg, "
            f"f1 {meta['first_frequency_hz']:.4g} Hz")
    else:
        summary = str(ct.raw({"file": "file", "table": "modes_file"}.get(kind, "deck"), ""))
    if carrier is not None:
        summary += f" ({carrier.n_modes} modes to {float(carrier.natural_frequency_hz.max()):.0f} Hz)"
    rows = source_rows(ct, "carrier", summary)
    files = {"file": ("file",), "table": ("modes_file", "compliance_file"), "plate": ()}.get(kind, ("deck",))
    for key in files:
        text = ct.raw(key)
        if isinstance(text, str) and _resolved(ct, text).is_file():
            rows.append(file_row("carrier file" if key == "file" else f"carrier {key.replace('_', ' ')}", text,
                                 _resolved(ct, text)))
    return rows


def _unit_rows(ut: Table) -> list[Provenance]:
    """A unit's row(s) (its modal data, position, masses, Q) and its modal table's row."""
    name = ut.raw("name", "?")
    summary = modes_summary(ut.raw("modes")) if isinstance(ut.raw("modes"), list) else ""
    if not summary and isinstance(ut.raw("modes_file"), str):
        summary = ut.raw("modes_file")
    rows = source_rows(ut, f"unit {name}", summary, {"modes": summary})
    text = ut.raw("modes_file")
    if isinstance(text, str) and _resolved(ut, text).is_file():
        rows.append(file_row(f"unit {name} modes file", text, _resolved(ut, text)))
    return rows


#: the joint-acceptance table shipped with the study covers sound speeds down to this fraction of
#: the nominal (lower sampled values extend it, at the cost of a recomputation per worker)
ACCEPTANCE_MIN_SOUND_SPEED_FRACTION = 0.8


def _with_acceptance(system: CoupledSystem, f_max_hz: float) -> CoupledSystem:
    """The system with its acoustic source's joint acceptances precomputed (once, in the main process)."""
    from ..physics.acoustic import acceptance_table

    srcs = list(system.excitation.sources)
    for i, src in enumerate(srcs):
        if src.kind == "acoustic":
            surf = system.carrier.surface
            k_max = 2 * np.pi * f_max_hz / (ACCEPTANCE_MIN_SOUND_SPEED_FRACTION * src.field.sound_speed_m_s)
            tab = acceptance_table(surf.points_m, surf.area_m2, surf.mode_shapes, src.field, k_max,
                                   normal=surf.mean_normal)
            srcs[i] = replace(src, acceptance=tab)
    return replace(system, excitation=replace(system.excitation, sources=tuple(srcs)))


# --------------------------------------------------------------------------- system
def read_system(root: Table, freq: FrequencySettings | None, provenance: list | None = None,
                load_cases: list | None = None):
    """Read ``[carrier]``, ``[[units]]`` and ``[excitation]``; build the nominal system.

    ``load_cases`` (from :func:`~impmob_uq.study.config_load_cases.read_load_cases`) replace
    ``[excitation]``: the nominal system carries the first case's base input, and every case's
    direction is checked against the carrier's base directions.

    ``provenance``, when given, receives the :class:`~impmob_uq.study.config_provenance.Provenance`
    rows of the carrier, its data files, the units and the excitation (their ``source`` keys).

    Returns
    -------
    system : CoupledSystem or None
    settings : CarrierSettings or None
    unit_modes : dict
        Unit name -> number of modes, for every unit that parsed (for parameter expansion even
        when the system could not be built).
    notes : list of str
        Legal but noteworthy facts (e.g. no static compliance for the residual).
    """
    problems: Problems = root.problems
    notes: list[str] = []
    ct = root.table("carrier", _CARRIER_KEYS)
    kind = None
    if ct is not None:
        if ct.has("kind"):
            kind = ct.string("kind", choices=CARRIER_KINDS)
        elif ct.has("file"):
            kind = "file"
        elif ct.has("modes_file"):
            kind = "table"
        else:
            ct.add(None, "cannot tell the carrier kind; give file = '<carrier.json>', modes_file = '<modes.csv>' "
                   "or kind = 'plate'")
        if kind is not None:
            bad = {"file": ("length_x_m", "length_y_m", "first_frequency_hz", "bending_stiffness_nm", "n_terms",
                            "modes_file", "compliance_file", "mass_kg", "points", "direction") + FE_CARRIER_KEYS,
                   "table": ("file", "length_x_m", "length_y_m", "first_frequency_hz", "bending_stiffness_nm",
                             "n_terms", "points") + FE_CARRIER_KEYS,
                   "plate": ("file", "modes_file", "compliance_file", "direction") + FE_CARRIER_KEYS}.get(
                kind, ("modes_file", "compliance_file", "length_x_m", "length_y_m", "first_frequency_hz",
                       "bending_stiffness_nm", "n_terms", "points", "direction"))
            for k in bad:
                if ct.has(k):
                    ct.add(k, f"not used by a carrier of kind {kind!r}")
    plate = kind == "plate"

    unit_tables = root.tables("units", _UNIT_KEYS)
    seen: set[str] = set()
    named = [s for ut in unit_tables if (s := _read_unit(ut, plate, seen)) is not None]
    unit_modes = {s.name: (s.builder.n_modes if s.builder is not None else None if s.modes is None else len(s.modes))
                  for s in named}
    specs = [s for s in named if s.modes is not None or s.builder is not None]
    raw_units = root.raw("units", [])
    complete_units = len(specs) == len(unit_tables) == (len(raw_units) if isinstance(raw_units, list) else 1)

    points = _read_points(ct) if ct is not None and plate else []
    exc_raw = root.raw("excitation")
    force_pos = []
    if plate and isinstance(exc_raw, dict) and isinstance(exc_raw.get("forces"), list):
        for i, f in enumerate(exc_raw["forces"]):
            if isinstance(f, dict):
                pos = f.get("position_m")
                if (isinstance(f.get("name"), str) and isinstance(pos, list) and len(pos) == 2
                        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pos)):
                    force_pos.append((f["name"], [float(v) for v in pos]))
                else:
                    problems.add(f"excitation.forces[{i}].position_m",
                                 "missing or not [x, y] numbers; a force on a plate carrier needs its position [m]")

    carrier, meta = None, {}
    use_residual = max_f = damped = None
    anchors = unit_anchors(specs)  # units on CONM2s of a Nastran deck (conm2 = <eid>)
    if anchors and kind is not None and kind not in FE_CARRIER_KINDS:
        refuse_anchors(problems, anchors, f"the carrier is of kind {kind!r}")
    if ct is not None and kind is not None:
        use_residual = ct.boolean("use_residual", True)
        damped = ct.boolean("damped_residual", None)  # None: the model's default (on for hysteretic)
        beta = ct.number("stiffness_damping_beta_s", None, unit="s", ge=0)
        acoustic = isinstance(exc_raw, dict) and "acoustic" in exc_raw
        spacing = None
        if acoustic and freq is not None:
            c_raw = exc_raw["acoustic"].get("sound_speed_m_s", 343.0) if isinstance(exc_raw["acoustic"], dict) else 343.0
            c_num = float(c_raw) if isinstance(c_raw, (int, float)) and not isinstance(c_raw, bool) and c_raw > 0 \
                else 343.0
            spacing = c_num / freq.max_hz / SURFACE_POINTS_PER_WAVELENGTH
        if kind != "plate" and ct.has("surface_spacing_m"):
            ct.add("surface_spacing_m", f"not used by a carrier of kind {kind!r} (only a plate computes its surface "
                   "grid)")
        if kind == "plate":
            carrier, meta = _plate_carrier(ct, specs, points, force_pos, None if freq is None else freq.max_hz,
                                           complete_units, spacing if acoustic else None)
            max_f = None if carrier is None else float(carrier.natural_frequency_hz.max())
        else:
            if kind in FE_CARRIER_KINDS:  # the analyst's own FE model (config_fe_carrier)
                carrier, meta = read_fe_carrier(ct, kind, freq, anchors=anchors, unit_names=[s.name for s in named])
            else:
                carrier, meta = _file_carrier(ct) if kind == "file" else _table_carrier(ct)
            max_f = ct.number("max_frequency_hz", None, unit="Hz", gt=0)
            if carrier is not None and max_f is not None:
                try:
                    carrier = carrier.truncated(max_f)
                except InputError as exc:
                    ct.add("max_frequency_hz", str(exc))
                    carrier = None
        if carrier is not None and beta is not None:
            try:
                carrier = replace(carrier, stiffness_damping_beta_s=beta)
            except InputError as exc:
                ct.add("stiffness_damping_beta_s", str(exc).removeprefix("carrier.stiffness_damping_beta_s: "))
                carrier = None
        if carrier is not None and damped is None:
            damped = carrier.damping_model == "hysteretic" or carrier.stiffness_damping_beta_s is not None
        if carrier is not None and damped and not use_residual:
            notes.append("carrier: damped_residual has no effect with use_residual = false")
        if carrier is not None and freq is not None:
            top = float(carrier.natural_frequency_hz.max())
            if use_residual and carrier.static_compliance is None:
                notes.append("carrier: no static compliance, so no static residual is used (use_residual ignored)")
            if top < 1.5 * freq.max_hz:
                notes.append(f"carrier: modes stop at {top:.1f} Hz, below 1.5 x the top analysis frequency "
                             f"({freq.max_hz:g} Hz)")

    # units on the carrier DOFs
    units = []
    c2 = meta.pop("_conm2", None)  # conm2 = "units": the anchors' CONM2s and the rigid CONM2 units
    if carrier is not None:
        for s in specs:
            anchor = None if c2 is None else c2.anchors.get(s.name)
            if anchor is not None and s.builder is not None:
                msg = set_anchor_position(s.builder, anchor["position_m"])
                if msg:
                    problems.add(f"{s.path}.reference_m", msg)
                    continue
            n_before = len(units)
            if s.builder is not None:
                try:
                    units.append(s.builder.build(carrier))
                except InputError as exc:
                    problems.add(s.path, str(exc))
                notes += [f"units.{s.name}: {n}" for n in getattr(s.builder, "notes", ())]
            elif s.dof not in carrier.dof_labels:
                problems.add(f"{s.path}.dof", f"{s.dof!r} is not a carrier DOF{suggest(s.dof, carrier.dof_labels)}; "
                             f"carrier DOFs are {list(carrier.dof_labels)}")
            else:
                try:
                    units.append(EquipmentUnit.from_modes(s.name, s.dof, s.modes, total_mass_kg=s.total_mass_kg,
                                                          residual_mass_kg=s.residual_mass_kg))
                except InputError as exc:
                    problems.add(s.path, str(exc))
            if anchor is not None and len(units) > n_before:
                bad, note = check_anchor_mass(units[-1], anchor)
                if bad:
                    problems.add(f"{s.path}.conm2", bad)
                elif note:
                    notes.append(f"units.{s.name}: {note}")
        if c2 is not None:
            notes += list(c2.notes)
        used = {}
        for s in specs:
            for d in (s.builder.dofs if s.builder is not None else [s.dof]):
                if d in used and d in carrier.dof_labels:
                    problems.add(f"{s.path}.dof", f"{d!r} already carries unit {used[d]!r}; expected one unit "
                                 "per interface DOF")
                used.setdefault(d, s.name)

    rows: list[Provenance] = []
    if ct is not None and kind is not None:
        rows += _carrier_rows(ct, kind, carrier, meta)
    for ut in unit_tables:
        rows += _unit_rows(ut)
    if load_cases is None:
        exc, forces = _read_excitation(root, freq, None if carrier is None else carrier.direction_labels, rows)
    else:
        from .config_load_cases import check_directions

        exc, forces = None, []
        if root.has("excitation"):
            problems.add("excitation", "not with [[load_cases]]: each load case gives its own base input; move the "
                         "input spectrum into the load cases")
        elif load_cases and (carrier is None or check_directions(root, load_cases, carrier.direction_labels)):
            exc = ([load_cases[0].source_tuple()], None, [])
    if exc is not None and carrier is not None and any(src[0] == "acoustic" for src in exc[0]):
        if carrier.surface is None:
            problems.add("excitation.acoustic", f"the carrier (kind {kind!r}) has no surface data (mode shapes on a "
                         "surface grid with areas and normals), needed for an acoustic load; use kind = 'plate', "
                         "or a carrier file written by the FE bridge with surface data (see docs/acoustic.md)")
            exc = None
        else:
            notes.append(f"excitation.acoustic: {exc[0][0][2].summary()}; field {exc[0][0][4].model}, "
                         f"{carrier.surface.n_points} surface points")
    if provenance is not None:
        provenance += rows
    if exc is not None and carrier is not None:
        for name, _pos, path in forces:
            if name not in carrier.force_labels:
                hint = suggest(name, carrier.force_labels)
                problems.add(f"{path}.name", f"{name!r} is not a force point of the carrier{hint}; carrier "
                             f"force points are {list(carrier.force_labels)}"
                             + (" (on a plate carrier give position_m)" if plate else ""))
                exc = None

    rigid = [] if c2 is None else list(c2.rigid)
    if not root.has("units") and not rigid:
        problems.add("units", "missing; expected one or more [[units]] tables")
    source = meta.pop("_source", None)
    settings = None
    if carrier is not None:
        settings = CarrierSettings(kind, source, max_f, bool(use_residual), carrier.n_modes, meta, bool(damped))
    if rigid:  # the deck's CONM2s no unit names: rigid units (no modes) at their grids
        unit_modes.update({u.name: 0 for u in rigid})
        if provenance is not None:
            deck = str(ct.raw("deck", ""))
            provenance += [Provenance(f"unit {name}", value, f"CONM2 of the carrier deck {deck} (rigid unit)",
                                      "fe_model") for name, value in c2.provenance]
    if carrier is None or exc is None or len(units) != len(unit_tables):
        return None, settings, unit_modes, notes
    units += rigid
    sources, coherence, _ = exc
    try:
        excitation = Excitation(tuple(Source(k, loc, psd, scale, fld) for k, loc, psd, scale, fld in sources),
                                coherence)
        system = CoupledSystem(carrier, tuple(units), excitation, use_residual=bool(use_residual),
                               damped_residual=bool(damped))
        if carrier.surface is not None and freq is not None:
            system = _with_acceptance(system, freq.max_hz)
    except InputError as exc_:
        problems.add("excitation" if "coherence" in str(exc_) or "source" in str(exc_) else "units", str(exc_))
        return None, settings, unit_modes, notes
    return system, settings, unit_modes, notes
