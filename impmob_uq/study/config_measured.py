"""``[[units]]`` of kind ``"measured"`` (a measured apparent mass, CSV or UFF 58) and
``"craig_bampton"`` (a reduced model from OP4, NPZ or CSV); every key in
``docs/study_file_measured.md``.

:func:`read_measured_unit` and :func:`read_craig_bampton_unit` read one unit table, record
every problem on it and return a builder (the protocol of :mod:`.config_units`), or ``None``
when the table has problems. The files are read (and a measured unit fitted) here, so a bad
file is a problem of the study file, reported with the others.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from ..errors import InputError
from .config_reader import unit_damping_ratios

#: the keys of the two kinds, beyond those a "modes" unit has (name, kind, position_m,
#: total_mass_kg, q, damping, description, source)
MEASURED_UNIT_KEYS: tuple[str, ...] = (
    "file", "format", "quantity", "point", "dofs", "fit", "fit_modes", "fit_band_hz",
    "stiffness_matrix", "mass_matrix", "n_boundary", "punch_file", "blank_cd", "mass_file", "stiffness_file",
    "interface_dofs", "points",
)
MEASURED_FORMATS = ("csv", "uff")
CRAIG_BAMPTON_FORMATS = ("op4", "npz", "csv")
_POINT_KEYS = ("boundary", "point", "position_m")
DIRECTIONS = ("x", "y", "z", "rx", "ry", "rz")


@dataclass
class UnitBuilder:
    """A unit read from a study file (:mod:`.config_units`): ``build(carrier)`` makes it.

    ``notes`` say what the readers did; ``fit`` is the :class:`~impmob_uq.equipment.modal_fit.ModalFit`
    of a measured unit with ``fit = true`` (its quality table for the report); ``band_hz`` is
    the measured band of a measured unit (the analysis grid must lie inside it).
    """

    name: str
    path: str
    n_modes: int | None
    dofs: list[str]
    points: list[tuple[str, list[float]]]
    make: Callable[[Any], Any] = field(repr=False)
    notes: list[str] = field(default_factory=list)
    fit: Any = None
    band_hz: tuple[float, float] | None = None

    def build(self, carrier):
        return self.make(carrier)


def _format(t, path: Path | None, choices, extensions) -> str | None:
    if t.has("format"):
        return t.string("format", choices=choices)
    if path is None:
        return None
    ext = path.suffix.lower().lstrip(".")
    fmt = extensions.get(ext)
    if fmt is None:
        t.add("format", f"missing, and the extension of {path.name!r} does not tell; expected one of {list(choices)}")
    return fmt


# --------------------------------------------------------------------------- measured
def read_measured_unit(t, name: str | None, plate: bool):
    """A ``kind = "measured"`` unit table (``docs/study_file_measured.md``)."""
    n0 = len(t.problems)
    from ..equipment.measured import MeasuredUnit
    from ..io.frf_files import read_frf_csv, read_frf_uff

    path = t.file("file", what="measured FRF file")
    fmt = _format(t, path, MEASURED_FORMATS, {"csv": "csv", "uff": "uff", "unv": "uff"})
    quantity = t.string("quantity", None, choices=("apparent_mass", "accelerance"))
    point = t.string("point", name)
    dofs = t.string_list("dofs", None)
    if dofs is not None and len(set(dofs)) != len(dofs):
        t.add("dofs", f"{dofs} repeats a DOF; expected distinct DOFs")
        dofs = None
    position = t.number_list("position_m", unit="m", length=2, ge=0) if plate else (
        t.number_list("position_m", unit="m", length=2, ge=0) if t.has("position_m") else None)
    total = t.number("total_mass_kg", None, unit="kg", gt=0)
    fit = t.boolean("fit", False)
    fit_modes = t.integer("fit_modes", None, ge=1, le=200)
    band = t.number_list("fit_band_hz", None, unit="Hz", length=2, gt=0, increasing=True)
    for key in ("fit_modes", "fit_band_hz"):
        if t.has(key) and fit is False:
            t.add(key, "given without fit = true; expected fit = true (or leave it out)")
    for key in ("q", "damping"):
        if t.has(key):
            t.add(key, "not used by a measured unit (its damping is in the data; a fit finds the modes' damping)")
    if path is None or fmt is None or point is None or (plate and position is None) or None in (fit,):
        return None
    try:
        if fmt == "csv":
            frf = read_frf_csv(path, quantity=quantity or "apparent_mass",
                               dof=dofs[0] if dofs and len(dofs) == 1 else "z")
        else:
            frf = read_frf_uff(path, quantity=quantity)
        chosen = tuple(dofs) if dofs is not None else frf.dofs
        labels = tuple(f"{point}.{d}" for d in chosen)
        unit = MeasuredUnit.from_frf(name or "unit", frf, labels, file_dofs=chosen, total_mass_kg=total)
    except InputError as exc:
        t.add("file", str(exc))
        return None
    notes = list(frf.notes)
    res = unit.resolution
    notes.append(f"measured {unit.band_hz[0]:g}-{unit.band_hz[1]:g} Hz, df/f up to {100 * res:.2g} %: peaks of Q up "
                 f"to {0.1 / res:.0f} interpolated within 1 %")
    result = None
    if fit:
        from ..equipment.modal_fit import fit_measured_unit

        try:
            result = fit_measured_unit(unit, n_modes=fit_modes, band_hz=None if band is None else tuple(band))
        except InputError as exc:
            t.add("fit", str(exc))
            return None
        notes += list(result.notes)
        notes.append(f"modal fit: {result.unit.n_modes} modes, rms relative error "
                     f"{result.rms_relative_error['all']:.3g}")
    if plate and list(chosen) != ["z"]:
        t.add("dofs", f"{list(chosen)}: a plate carrier has one out-of-plane DOF per point; expected dofs = ['z']")
    if name is None or len(t.problems) > n0:
        return None
    built = unit if result is None else result.unit
    points = [(d, list(position)) for d in labels] if plate else []
    return UnitBuilder(name=name, path=t.path, n_modes=built.n_modes, dofs=list(labels), points=points,
                       make=_maker(name, built), notes=notes, fit=result, band_hz=unit.band_hz)


def _maker(name, unit):
    """build(carrier): the unit, once its interface DOFs are checked against the carrier."""
    def make(carrier):
        labels = getattr(carrier, "dof_labels", None)
        if labels is not None:
            missing = [d for d in unit.interface_dofs if d not in labels]
            if missing:
                raise InputError(f"interface DOF(s) {missing} of unit {name!r} are not carrier DOFs; carrier DOFs are "
                                 f"{list(labels)}")
        return unit
    return make


# --------------------------------------------------------------------------- Craig-Bampton
def _read_cb_model(t):
    """(CraigBamptonModel, BoundaryGeometry or None) from the table's files, or None."""
    from ..io.equipment_files_cb import read_craig_bampton_csv, read_craig_bampton_npz, read_craig_bampton_op4

    csv_pair = t.has("mass_file") or t.has("stiffness_file")
    if csv_pair:
        mpath = t.file("mass_file", what="Craig-Bampton mass matrix CSV")
        kpath = t.file("stiffness_file", what="Craig-Bampton stiffness matrix CSV")
        if t.has("file"):
            t.add("file", "given with mass_file/stiffness_file; expected one or the other")
            return None
        if t.has("format") and t.raw("format") != "csv":
            t.add("format", f"{t.raw('format')!r} with mass_file/stiffness_file; expected 'csv'")
            return None
        if mpath is None or kpath is None:
            return None
        fmt = "csv"
    else:
        path = t.file("file", what="Craig-Bampton file")
        if path is not None and path.suffix.lower() == ".csv" and not t.has("format"):
            t.add("file", f"{path.name!r}: a CSV delivery is two labelled matrices; give mass_file and "
                  "stiffness_file instead of file")
            return None
        fmt = _format(t, path, CRAIG_BAMPTON_FORMATS, {"op4": "op4", "npz": "npz"})
        if fmt == "csv":
            t.add("format", "'csv' needs mass_file and stiffness_file (one labelled matrix each)")
            return None
        if path is None or fmt is None:
            return None
    op4_keys = ("stiffness_matrix", "mass_matrix", "n_boundary", "punch_file", "blank_cd")
    if fmt != "op4":
        for key in op4_keys:
            if t.has(key):
                t.add(key, f"only for an OP4 file; the format is {fmt!r}")
        if any(t.has(k) for k in op4_keys):
            return None
    try:
        if fmt == "csv":
            return read_craig_bampton_csv(mpath, kpath), None
        if fmt == "npz":
            return read_craig_bampton_npz(path), None
        kname = t.string("stiffness_matrix", "KAA")
        mname = t.string("mass_matrix", "MAA")
        nb = t.integer("n_boundary", None, ge=1)
        punch = t.file("punch_file", None, what="Nastran punch/assembly file")
        blank = t.string("blank_cd", "basic", choices=("basic", "cp"))
        if None in (kname, mname, blank) or (t.has("punch_file") and punch is None) or (t.has("n_boundary")
                                                                                          and nb is None):
            return None
        return read_craig_bampton_op4(path, stiffness=kname, mass=mname, n_boundary=nb, punch=punch,
                                      blank_cd=blank)
    except InputError as exc:
        t.add("mass_file" if fmt == "csv" else "file", str(exc))
        return None


def read_craig_bampton_unit(t, name: str | None, plate: bool):
    """A ``kind = "craig_bampton"`` unit table (``docs/study_file_measured.md``)."""
    n0 = len(t.problems)
    got = _read_cb_model(t)
    total = t.number("total_mass_kg", None, unit="kg", gt=0)
    dofs_filter = t.string_list("dofs", None, choices=DIRECTIONS)
    how = t.exclusive(("interface_dofs", "points"), what=" (the carrier DOFs of the boundary DOFs)")
    if how == "interface_dofs" and plate:
        t.add("interface_dofs", "a plate carrier needs the boundary points' positions; give [[units.points]] tables "
              "with boundary, point and position_m")
        how = None
    for key in ("position_m", "point", "fit", "fit_modes", "fit_band_hz", "quantity"):
        if t.has(key):
            t.add(key, "not used by a Craig-Bampton unit" + (" (give position_m in each [[units.points]] table)"
                                                             if key == "position_m" else ""))
    if got is None:
        if how is not None:  # still read the mapping keys, for their own problems
            t.string_list("interface_dofs") if how == "interface_dofs" else t.tables("points", _POINT_KEYS)
        return None
    cb, geom = got
    if geom is not None:  # the rigid-body check of a Nastran delivery, and K_bb exactly off the rigid motions
        try:
            cb = cb.project_rigid_body_modes(geom.rigid_body_modes(cb.boundary_dofs, geom.centroid))
        except InputError as exc:
            t.add("punch_file", str(exc))
            return None
    xi = unit_damping_ratios(t, cb.n_modes)
    keep = list(range(cb.n_boundary))
    if dofs_filter is not None:
        keep = [i for i, d in enumerate(cb.boundary_dofs) if d.rsplit(".", 1)[-1] in dofs_filter]
        if not keep:
            t.add("dofs", f"{dofs_filter} selects none of the boundary DOFs {list(cb.boundary_dofs)[:8]}...")
            return None
    names = [cb.boundary_dofs[i] for i in keep]
    if plate and any(n.rsplit(".", 1)[-1] != "z" for n in names):
        t.add("dofs", "a plate carrier has one out-of-plane DOF per point; expected dofs = ['z'] (the boundary DOFs "
              "along z)")
        return None
    labels, points = None, []
    if how == "interface_dofs":
        labels = t.string_list("interface_dofs")
        if labels is not None and len(labels) != len(names):
            t.add("interface_dofs", f"{len(labels)} labels for {len(names)} boundary DOFs {names[:6]}...; expected one "
                  "carrier DOF label per (kept) boundary DOF, in their order")
            labels = None
    elif how == "points":
        rows = t.tables("points", _POINT_KEYS, required=True)
        mapping, pos = {}, {}
        for r in rows:
            b = r.string("boundary")
            p = r.string("point")
            xy = r.number_list("position_m", unit="m", length=2, ge=0) if plate else (
                r.number_list("position_m", unit="m", length=2, ge=0) if r.has("position_m") else None)
            if b is not None and p is not None:
                if b in mapping:
                    r.add("boundary", f"{b!r} given twice; expected each boundary point once")
                mapping[b] = p
                pos[b] = xy
        if len(mapping) == len(rows):
            prefixes = {n.rsplit(".", 1)[0] for n in names}
            missing = sorted(prefixes - set(mapping))
            extra = sorted(set(mapping) - prefixes)
            if missing or extra:
                t.add("points", f"boundary points {missing} have no [[units.points]] table" if missing else
                      f"[[units.points]] boundary {extra} is not a boundary point of the model; its points are "
                      f"{sorted(prefixes)}")
            elif not (plate and any(v is None for v in pos.values())):
                labels = [f"{mapping[n.rsplit('.', 1)[0]]}.{n.rsplit('.', 1)[-1]}" for n in names]
                points = [(lab, list(pos[n.rsplit('.', 1)[0]])) for lab, n in zip(labels, names)] if plate else []
    if labels is None or xi is None or name is None or len(t.problems) > n0:
        return None
    if len(set(labels)) != len(labels):
        t.add(how, "two boundary DOFs map to one carrier DOF; expected distinct carrier DOFs")
        return None
    if len(keep) < cb.n_boundary:
        import numpy as np

        ix = np.asarray(keep)
        from ..equipment.craig_bampton import CraigBamptonModel

        cb = CraigBamptonModel(tuple(names), cb.boundary_mass[np.ix_(ix, ix)], cb.coupling_mass[ix],
                               cb.modal_frequency_hz, None if cb.boundary_stiffness is None
                               else cb.boundary_stiffness[np.ix_(ix, ix)], cb.source,
                               cb.notes + (f"boundary DOFs kept: {dofs_filter}",))
    try:
        unit = cb.to_unit(name, labels, damping_ratio=xi, total_mass_kg=total)
    except InputError as exc:
        t.add(how, str(exc))
        return None
    return UnitBuilder(name=name, path=t.path, n_modes=unit.n_modes, dofs=list(labels), points=points,
                       make=_maker(name, unit), notes=list(cb.notes))
