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

A unit of any kind may name a CONM2 of a Nastran deck carrier as its anchor (``conm2 = <eid>``,
:func:`read_unit_anchor`, with ``[carrier] conm2 = "units"``): its interface point is then that
CONM2's grid (:mod:`.config_fe_carrier` places it), and an effective-mass table's ``reference_m``
defaults to the grid's position (:func:`set_anchor_position`). The CONM2s no unit names become
rigid units (:func:`rigid_conm2_unit`).
"""

from __future__ import annotations

import re

import numpy as np

from ..equipment.rigid import RIGID_DOFS
from ..errors import InputError
from .config_measured import (
    MEASURED_UNIT_KEYS,
    UnitBuilder,
    read_craig_bampton_unit,
    read_measured_unit,
)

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
#: keys every unit kind takes: ``conm2``, the CONM2 of a Nastran deck carrier the unit stands for
ANCHOR_KEYS: tuple[str, ...] = ("conm2",)
#: an anchored effective-mass table's ``reference_m`` must lie this close to the CONM2's grid [m]
ANCHOR_TOLERANCE_M = 1e-3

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


# --------------------------------------------------------------------------- CONM2 anchors and rigid units
def read_unit_anchor(t) -> int | None:
    """``conm2 = <eid>`` of a ``[[units]]`` table (any kind), or None when absent or bad (recorded)."""
    if not t.has("conm2"):
        return None
    return t.integer("conm2", ge=1)


def set_anchor_position(builder, position_m) -> str | None:
    """Tell an anchored unit's builder where its CONM2's grid is [m, basic frame].

    An effective-mass table without ``reference_m`` takes the grid as its reference point; with
    one, it must lie within :data:`ANCHOR_TOLERANCE_M` of the grid. Returns the problem (a
    message for the unit's ``reference_m``) or None. Other kinds have no reference point.
    """
    hook = getattr(builder, "anchor_reference", None)
    return None if hook is None else hook(np.asarray(position_m, dtype=float))


def unit_mass_kg(unit) -> float | None:
    """A unit's mass [kg]: its ``total_mass_kg``, else the largest translational diagonal term of
    its rigid mass (a "modes" unit: the effective masses plus the residual), else None."""
    if getattr(unit, "total_mass_kg", None) is not None:
        return float(unit.total_mass_kg)
    try:
        rigid = np.asarray(unit.rigid_mass, dtype=float)
    except (AttributeError, NotImplementedError, TypeError, ValueError):
        return None
    labels = list(unit.reference_dofs)
    trans = [i for i, d in enumerate(labels) if d.rsplit(".", 1)[-1] in ("x", "y", "z")]
    if rigid.ndim != 2 or not trans:
        return None
    return float(max(rigid[i, i] for i in trans))


def rigid_conm2_unit(name: str, point: str, mass_kg: float, cg_m, inertia_kg_m2, reference_m, dofs):
    """A rigid unit (no modes) of a deck's CONM2: its 6 x 6 rigid mass about ``reference_m`` (the
    grid, :func:`~impmob_uq.equipment.rigid.rigid_mass_matrix`: mass, CG offset, inertia about the
    CG) on the DOFs ``dofs`` of point ``point`` (the others are not coupled: on a grid without
    rotations, the offset's rotational coupling and the inertia are not in the model).

    With a positive definite inertia the unit keeps its :class:`~impmob_uq.equipment.rigid.RigidBody`
    (mass, CG and inertia can be sampled, ``unit:NAME.rigid_mass``, ``.cg_x``, ...); a point mass
    (zero inertia) or a semidefinite one has the rigid mass matrix only.

    Raises
    ------
    InputError
        A mass <= 0, an inertia that is no body's (``check_inertia``).
    """
    from ..equipment.effective_mass import EffectiveMassUnit, effective_mass_unit
    from ..equipment.rigid import (
        RigidBody,
        check_inertia,
        dof_indices,
        rigid_mass_matrix,
    )

    if not np.isfinite(mass_kg) or mass_kg <= 0:
        raise InputError(f"unit {name!r}: CONM2 mass {mass_kg!r} kg; expected a mass > 0 kg")
    inertia = check_inertia(f"unit {name!r} inertia (CONM2)", inertia_kg_m2, allow_semidefinite=True)
    ref = np.asarray(reference_m, dtype=float)
    if np.linalg.eigvalsh(inertia)[0] > 1e-9 * max(float(np.max(np.abs(inertia))), 1e-300):
        body = RigidBody(mass_kg, np.asarray(cg_m, dtype=float), inertia)
        return effective_mass_unit(name, np.zeros(0), np.zeros((0, 6)), damping_ratio=np.zeros(0), rigid_body=body,
                                   reference_m=ref, dofs=tuple(dofs), point=point)
    m6 = rigid_mass_matrix(mass_kg, np.asarray(cg_m, dtype=float), inertia, ref)
    sel = dof_indices(tuple(dofs), f"unit {name!r}.dofs")
    m6.setflags(write=False)
    return EffectiveMassUnit(name=name, interface_dofs=tuple(f"{point}.{RIGID_DOFS[i]}" for i in sel),
                             natural_frequency_hz=np.zeros(0), damping_ratio=np.zeros(0),
                             participation=np.zeros((0, len(sel))), residual_mass=m6[np.ix_(sel, sel)],
                             total_mass_kg=float(mass_kg), rigid_body=None, rigid_mass_full=m6, reference_m=ref,
                             dof_selection=tuple(sel))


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
    # a unit anchored on a CONM2 (conm2 = <eid>) without reference_m: the CONM2's grid, known once
    # the deck is converted (set_anchor_position); its checks that depend on it wait until then
    deferred = t.has("conm2") and not has_feet and not t.has("reference_m")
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
    ref_box = [reference]

    def make(carrier):
        from .config_reader import suggest

        missing = [d for d in iface if d not in carrier.dof_labels]
        if missing:
            raise InputError(f"interface DOF(s) {missing} of unit {name!r} are not carrier DOFs"
                             f"{suggest(missing[0], carrier.dof_labels)}; carrier DOFs are {list(carrier.dof_labels)}")
        return effective_mass_unit(name, f, ln, damping_ratio=zeta, reference_m=ref_box[0], dofs=dofs,
                                   feet=feet or None, point=None if feet else (point or name), mode_labels=labels,
                                   **rigid_kw)

    # the checks that need no carrier (residual, inertia, feet) run now: one problem per table (for an
    # anchored unit without reference_m, now only when they do not depend on the reference point)
    if not deferred or set(dofs) <= {"x", "y", "z"}:
        try:
            make_unit = effective_mass_unit(name, f, ln, damping_ratio=zeta, reference_m=reference, dofs=dofs,
                                            feet=feet or None, point=None if feet else (point or name),
                                            mode_labels=labels, **rigid_kw)
        except InputError as exc:
            t.add(None, str(exc))
            return None
        assert make_unit.interface_dofs == tuple(iface)
    builder = UnitBuilder(name, path, len(f), iface, points, make)
    if t.has("conm2") and not has_feet:
        def anchor_reference(pos):
            if deferred:
                ref_box[0] = [float(v) for v in pos]
                return None
            dist = float(np.linalg.norm(np.asarray(reference, dtype=float) - pos))
            if dist > ANCHOR_TOLERANCE_M:
                return (f"{reference} m is {dist:.4g} m from the grid of its CONM2 at {np.round(pos, 9).tolist()} m "
                        f"(the unit's interface point); expected that point within {ANCHOR_TOLERANCE_M:g} m, or "
                        "leave reference_m out (the grid is taken)")
            return None

        builder.anchor_reference = anchor_reference
    return builder
