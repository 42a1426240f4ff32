"""``[[units]]`` of other kinds than ``"modes"`` (parallel oscillators on one DOF, read by
:mod:`.config_system`): effective-mass tables, Craig-Bampton models, measured apparent mass.

:func:`read_unit_kind` reads one unit table of the given kind, records every problem on the
table and returns a builder, or ``None`` when the table has problems. A builder has

* ``name`` (str), ``path`` (the table's path, for messages), ``n_modes`` (int or None),
* ``dofs``: the carrier interface DOF labels the unit attaches to,
* ``points``: ``[(dof label, [x, y] m)]``, the positions a plate carrier needs (empty otherwise),
* ``build(carrier)`` -> the unit object (raises :class:`~impmob_uq.errors.InputError`).

Kind ``"effective_mass_table"`` is read here (keys in ``docs/study_file_units.md``); kinds
``"measured"`` and ``"craig_bampton"`` by :mod:`.config_measured`.
"""

from __future__ import annotations

import re

import numpy as np

from ..equipment.rigid import RIGID_DOFS
from ..errors import InputError

from .config_measured import MEASURED_UNIT_KEYS, UnitBuilder, read_craig_bampton_unit, read_measured_unit

#: keys of an effective-mass-table unit beyond those of a "modes" unit
EFFECTIVE_MASS_KEYS: tuple[str, ...] = ("dofs", "point", "mass_kg", "cg_m", "inertia_kg_m2", "rigid_mass_matrix",
                                        "reference_m", "feet")
#: keys of one ``[[units.modes]]`` entry of an effective-mass table (inline modes)
MODE_KEYS: tuple[str, ...] = ("frequency_hz", "participation", "q", "damping", "label")
#: keys of one ``[[units.feet]]`` table
FOOT_KEYS: tuple[str, ...] = ("name", "position_m", "dofs", "point")

#: unit kinds; "modes" is read by config_system itself
UNIT_KINDS: tuple[str, ...] = ("modes", "effective_mass_table", "measured", "craig_bampton")
#: keys the other kinds use, beyond those of a "modes" unit
UNIT_KIND_KEYS: tuple[str, ...] = tuple(dict.fromkeys(EFFECTIVE_MASS_KEYS + tuple(MEASURED_UNIT_KEYS)))

#: keys of a "modes" unit (config_system._UNIT_KEYS without the other kinds' keys)
_MODES_UNIT_KEYS = ("kind", "name", "dof", "position_m", "total_mass_kg", "residual_mass_kg", "modes", "modes_file",
                    "q", "damping", "description", "source")
_FOOT_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
#: the DOFs a plate carrier has at a point (out of plane), and a plate unit's default DOFs
PLATE_DOFS = ("z",)
PLATE_UNIT_DOFS = ("z", "rx", "ry")


def reject_kind_keys(t, kind: str = "modes") -> None:
    """Record a problem for every key of the other unit kinds in a unit of kind ``kind``."""
    for key in UNIT_KIND_KEYS:
        if t.has(key):
            t.add(key, f"not used by a unit of kind {kind!r}; it belongs to kind 'effective_mass_table'"
                  + (", 'measured' or 'craig_bampton'" if MEASURED_UNIT_KEYS else "")
                  + " (give kind = ...)")


def read_unit_kind(t, kind: str, name: str | None, plate: bool):
    """Read a ``[[units]]`` table of kind ``kind`` (not ``"modes"``); see the module docstring."""
    if kind == "effective_mass_table":
        return read_effective_mass_unit(t, name, plate)
    if kind in ("measured", "craig_bampton"):
        reader = read_measured_unit if kind == "measured" else read_craig_bampton_unit
        return reader(t, name, plate)
    t.add("kind", f"{kind!r}: unit kind not available")
    return None


# --------------------------------------------------------------------------- effective-mass table
def _point3(t, key: str, default=None, *, where=None) -> list[float] | None:
    """[x, y] or [x, y, z] [m] -> [x, y, z] (z = 0 for two values)."""
    raw = t.raw(key)
    if raw is None:
        if default is None:
            t.add(key, "missing; expected a point [x, y, z] [m]")
        return default
    if not isinstance(raw, list) or len(raw) not in (2, 3):
        t.add(key, f"expected a point [x, y, z] (or [x, y] with z = 0) [m], got {raw!r}")
        return None
    vals = t.number_list(key, unit="m")
    return None if vals is None else (vals + [0.0])[:3]


def _damping_values(t, n: int) -> list[float] | None:
    """Unit-level ``q``/``damping`` (scalar or one per mode) as damping ratios, or None if absent."""
    key = t.exclusive(("q", "damping"), required=False, what=" (Q or viscous damping ratio of the modes)")
    if key is None:
        return None
    if isinstance(t.raw(key), list):
        vals = t.number_list(key, length=n, gt=0, le=None if key == "q" else 1.0)
    else:
        v = t.number(key, gt=0, le=None if key == "q" else 1.0)
        vals = None if v is None else [v] * n
    if vals is None:
        return None
    return [0.5 / v for v in vals] if key == "q" else vals


def _inline_modes(t):
    """``modes = [{frequency_hz, participation, q|damping, label}, ...]`` -> (f, L, zeta or None, labels) or None."""
    rows = t.tables("modes", MODE_KEYS)
    raw = t.raw("modes")
    if not isinstance(raw, list) or not raw:
        t.add("modes", "expected a non-empty list of tables {frequency_hz = ..., participation = [Lx, Ly, Lz, Lrx, "
              "Lry, Lrz], q = ...}")
        return None
    if len(rows) != len(raw):
        return None
    f, ln, zeta, labels, ok = [], [], [], [], True
    for r in rows:
        fi = r.number("frequency_hz", unit="Hz", gt=0)
        li = r.number_list("participation", length=6)
        key = r.exclusive(("q", "damping"), required=False)
        zi = None
        if key is not None:
            v = r.number(key, gt=0, le=None if key == "q" else 1.0)
            zi = None if v is None else (0.5 / v if key == "q" else v)
            ok = ok and zi is not None
        lab = r.string("label", None)
        if fi is None or li is None:
            ok = False
            continue
        f.append(fi)
        ln.append(li)
        zeta.append(zi)
        labels.append(lab)
    if not ok:
        return None
    labels = None if all(lab is None for lab in labels) else [lab or f"f{i + 1}" for i, lab in enumerate(labels)]
    return np.array(f), np.array(ln), zeta, labels


def _file_modes(t):
    from ..io.equipment_files import read_effective_mass_table

    path = t.file("modes_file", what="effective-mass table")
    if path is None:
        return None
    try:
        tab = read_effective_mass_table(path)
    except InputError as exc:
        t.add("modes_file", str(exc))
        return None
    zeta = [None] * tab.n_modes if tab.damping_ratio is None else list(tab.damping_ratio)
    return tab.frequency_hz, tab.participation, zeta, None if tab.mode_labels is None else list(tab.mode_labels)


def _inertia(t):
    raw = t.raw("inertia_kg_m2")
    if isinstance(raw, list) and raw and all(isinstance(r, list) for r in raw):
        rows = t.number_rows("inertia_kg_m2", columns=("x", "y", "z"))
        if rows is None:
            return None
        if len(rows) != 3:
            t.add("inertia_kg_m2", f"{len(rows)} rows; expected the 3 x 3 inertia tensor about the CG [kg m^2]")
            return None
        return np.array(rows)
    vals = t.number_list("inertia_kg_m2", length=3, gt=0)
    return None if vals is None else np.diag(vals)


def _rigid(t):
    """RigidBody or a 6 x 6 matrix, from mass_kg + cg_m + inertia_kg_m2 or rigid_mass_matrix."""
    from ..equipment.rigid import RigidBody

    if t.has("rigid_mass_matrix"):
        for k in ("mass_kg", "cg_m", "inertia_kg_m2"):
            if t.has(k):
                t.add(k, "give the rigid mass as mass_kg, cg_m and inertia_kg_m2, or as rigid_mass_matrix, not both")
        rows = t.number_rows("rigid_mass_matrix", columns=RIGID_DOFS)
        if rows is None:
            return None
        if len(rows) != 6:
            t.add("rigid_mass_matrix", f"{len(rows)} rows; expected the 6 x 6 matrix about reference_m")
            return None
        return np.array(rows)
    mass = t.number("mass_kg", unit="kg", gt=0)
    cg = _point3(t, "cg_m")
    j = _inertia(t) if t.has("inertia_kg_m2") else None
    if not t.has("inertia_kg_m2"):
        t.add("inertia_kg_m2", "missing; expected the inertia about the CG, [Ixx, Iyy, Izz] or a 3 x 3 tensor [kg m^2] "
              "(or give rigid_mass_matrix instead of mass_kg, cg_m and inertia_kg_m2)")
    if None in (mass, cg) or j is None:
        return None
    try:
        return RigidBody(mass, cg, j)
    except InputError as exc:
        t.add("inertia_kg_m2", str(exc).removeprefix("inertia_kg_m2: "))
        return None


def _feet(t, name: str | None, plate: bool):
    from ..equipment.effective_mass import Foot

    feet, ok = [], True
    tables = t.tables("feet", FOOT_KEYS)
    raw = t.raw("feet")
    if isinstance(raw, list) and len(tables) != len(raw):
        ok = False
    for ft in tables:
        fname = ft.string("name")
        if fname is not None and not _FOOT_NAME_RE.match(fname):
            ft.add("name", f"{fname!r}: expected letters, digits, '_' or '-' only (it is part of the DOF labels "
                   "'<unit>.<foot>.<dof>')")
            fname = None
        pos = _point3(ft, "position_m")
        dofs = ft.string_list("dofs", list(PLATE_DOFS if plate else ("x", "y", "z")), choices=RIGID_DOFS)
        if plate and dofs is not None and list(dofs) != ["z"]:
            ft.add("dofs", f"{dofs}: a plate carrier has out-of-plane DOFs only; expected ['z']")
            dofs = None
        point = ft.string("point", None)
        if plate and point is not None:
            ft.add("point", "not used on a plate carrier (the foot's DOF is '<unit>.<foot>.z' at position_m)")
            point = None
        if None in (fname, pos, dofs):
            ok = False
            continue
        feet.append(Foot(fname, pos, tuple(dofs), point or (f"{name}.{fname}" if name else None)))
    names = [f.name for f in feet]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        t.add("feet", f"foot names {dup} repeat; expected distinct names")
        ok = False
    return feet if ok else None


def read_effective_mass_unit(t, name: str | None, plate: bool):
    """``[[units]] kind = "effective_mass_table"`` -> builder, or None (problems recorded on ``t``)."""
    from ..equipment.effective_mass import effective_mass_unit

    allowed = set(EFFECTIVE_MASS_KEYS) | {"kind", "name", "modes", "modes_file", "q", "damping", "position_m",
                                          "description", "source"}
    for key in t.data:
        if key in set(_MODES_UNIT_KEYS) | set(UNIT_KIND_KEYS) and key not in allowed:
            t.add(key, "not used by a unit of kind 'effective_mass_table' (its rigid mass is mass_kg, cg_m and "
                  "inertia_kg_m2, its residual mass follows from them)" if key in ("total_mass_kg", "residual_mass_kg")
                  else "not used by a unit of kind 'effective_mass_table'")
    has_feet = t.has("feet")
    default_dofs = (PLATE_UNIT_DOFS if has_feet else PLATE_DOFS) if plate else RIGID_DOFS
    dofs = t.string_list("dofs", list(default_dofs), choices=RIGID_DOFS)
    if dofs is not None and len(set(dofs)) != len(dofs):
        t.add("dofs", f"{dofs} repeats a DOF; expected distinct DOFs")
        dofs = None
    if plate and dofs is not None and not set(dofs) <= set(PLATE_UNIT_DOFS if has_feet else PLATE_DOFS):
        t.add("dofs", f"{dofs}: on a plate carrier (out-of-plane DOFs only) a unit on one point has ['z'] and a unit "
              f"on feet a subset of {list(PLATE_UNIT_DOFS)}")
        dofs = None
    source = t.exclusive(("modes", "modes_file"), what=" (the unit's modal effective-mass table)")
    modes = None
    if source == "modes":
        modes = _inline_modes(t)
    elif source == "modes_file":
        modes = _file_modes(t)
    zeta = None
    if modes is not None:
        f, ln, per_mode, labels = modes
        unit_level = _damping_values(t, len(f))
        zeta = [z if z is not None else (None if unit_level is None else unit_level[i]) for i, z in enumerate(per_mode)]
        if any(z is None for z in zeta):
            if not (t.has("q") or t.has("damping")):
                t.add(None, "missing damping: give q or damping (one value or one per mode), or per mode in the "
                      "table/file")
            zeta = None
    rigid = _rigid(t)
    feet = _feet(t, name, plate) if has_feet else []
    point = t.string("point", None)
    position = None
    if has_feet:
        if point is not None:
            t.add("point", "not used with feet (each foot has its own point)")
        reference = _point3(t, "reference_m")
        if t.has("position_m"):
            t.add("position_m", "not used with feet (give each foot's position_m and the unit's reference_m)")
    else:
        if plate:
            position = t.number_list("position_m", unit="m", length=2, ge=0)
            if point is not None:
                t.add("point", "not used on a plate carrier (the unit's DOF is '<name>.z' at position_m)")
                point = None
        elif t.has("position_m"):  # documentation only
            _point3(t, "position_m")
        default_ref = [0.0, 0.0, 0.0] if position is None else [position[0], position[1], 0.0]
        reference = _point3(t, "reference_m", default_ref) if t.has("reference_m") else default_ref
    if name is None or any(v is None for v in (dofs, modes, zeta, rigid, feet, reference)) or (
            plate and not has_feet and position is None):
        return None
    f, ln, _per, labels = modes
    if feet:
        iface = [f"{ft.point}.{d}" for ft in feet for d in ft.dofs]
        points = [(f"{ft.point}.z", ft.position_m[:2]) for ft in feet] if plate else []
    else:
        pt = point or name
        iface = [f"{pt}.{d}" for d in dofs]
        points = [(f"{pt}.z", list(position))] if plate else []
    rigid_kw = {"rigid_mass_matrix": rigid} if isinstance(rigid, np.ndarray) else {"rigid_body": rigid}
    path = t.path

    def make(carrier):
        from .config_reader import suggest

        missing = [d for d in iface if d not in carrier.dof_labels]
        if missing:
            raise InputError(f"interface DOF(s) {missing} of unit {name!r} are not carrier DOFs"
                             f"{suggest(missing[0], carrier.dof_labels)}; carrier DOFs are {list(carrier.dof_labels)}")
        return effective_mass_unit(name, f, ln, damping_ratio=zeta, reference_m=reference, dofs=dofs,
                                   feet=feet or None, point=None if feet else (point or name), mode_labels=labels,
                                   **rigid_kw)

    # the checks that need no carrier (residual, inertia, feet) run now: one problem per table
    try:
        make_unit = effective_mass_unit(name, f, ln, damping_ratio=zeta, reference_m=reference, dofs=dofs,
                                        feet=feet or None, point=None if feet else (point or name),
                                        mode_labels=labels, **rigid_kw)
    except InputError as exc:
        t.add(None, str(exc))
        return None
    assert make_unit.interface_dofs == tuple(iface)
    return UnitBuilder(name, path, len(f), iface, points, make)
