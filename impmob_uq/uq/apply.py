"""Map sampled parameter values onto the nominal model: a batched CoupledSystem per chunk.

A parameter's ``target`` names what it changes (1-based mode indices, ``*`` = all modes):

===============================  ==============================================================
target                           meaning
===============================  ==============================================================
``carrier.stiffness``            factor k on all carrier stiffness: f_n x sqrt(k), G_res / k
``carrier.frequency[i|*]``       carrier natural frequencies [Hz]
``carrier.damping[i|*]``         carrier damping (viscous ratio or loss factor)
``carrier.q[i|*]``               carrier Q (xi = 1/(2Q) viscous, eta = 1/Q hysteretic)
``carrier.shape[i|*]``           factor on mode i's shape values at the interface DOFs
``unit:NAME.frequency[i|*]``     unit natural frequencies [Hz]
``unit:NAME.damping[i|*]``       unit damping ratios
``unit:NAME.q[i|*]``             unit Q (xi = 1/(2Q))
``unit:NAME.mass[i|*]``          unit effective masses [kg] (L_n x sqrt(factor)); for a 1-DOF
                                 unit with a total mass the residual mass takes up the change
                                 (total mass is weighed, effective masses are not), floored at 0
``unit:NAME.mass_<dof>[i|*]``    effective mass of mode i in one unit DOF direction, ``<dof>`` one of
                                 x, y, z, rx, ry, rz (the unit DOF whose label ends in it): that
                                 component of L_n x sqrt(factor); ``value`` sets L_n,dof^2 [kg,
                                 kg m^2]
``unit:NAME.residual_mass``      unit residual mass m_B
``unit:NAME.rigid_mass``         effective-mass-table units: rigid mass (factor on the mass and the
                                 inertia, the CG kept; ``value`` sets the mass [kg])
``unit:NAME.cg_x``               effective-mass-table units with mass, CG and inertia: CG
                                 coordinate (also ``cg_y``, ``cg_z``; ``value`` [m]; ``factor`` on
                                 its offset from the reference point)
``unit:NAME.inertia``            the same units: factor on the inertia tensor about the CG
``unit:NAME.inertia_xx``         the same units: one diagonal term of the inertia about the CG
                                 (also ``inertia_yy``, ``inertia_zz``; factor or ``value`` [kg m^2])
``excitation.level``             input PSD level of the base and point-force sources (the
                                 mechanical path; not the acoustic source, which has its own)
``excitation.acoustic_level``    acoustic pressure PSD level only (the SPL offset)
``excitation.sound_speed``       sound speed of the acoustic field [m/s] (the joint acceptances
                                 are read from their k table at k = 2 pi f / c)
===============================  ==============================================================

Modes: ``factor`` multiplies the nominal, ``value`` replaces it, ``offset_db`` adds dB
(``excitation.level`` and ``excitation.acoustic_level`` only: PSD x 10^(dB/10)). All ``value`` parameters are applied first, then
the factors (which commute), so the result does not depend on the order of the parameters.

The residual compliance of the truncated modes (Eq. 20) is computed once from the nominal
carrier and only scaled by the stiffness factor: scatter of the retained modes does not change
what the truncated modes contribute. Every other switch of the nominal system
(``use_residual``, ``damped_residual``, ...) is carried to the samples unchanged: the batched
system is ``dataclasses.replace(system, carrier=..., units=...)``.

For an effective-mass-table unit (:class:`~impmob_uq.equipment.effective_mass.EffectiveMassUnit`)
the residual mass takes up every mass change (effective masses, rigid mass, CG, inertia):
``m_B = M_rigid - sum_n L_n^T L_n`` per sample over the unit DOFs, with negative eigenvalues set
to zero (the analogue of the 1-DOF floor). A unit that is not modal (e.g. a measured apparent
mass) takes no targets; a target a unit kind does not have is refused by :func:`parse_target`.

Each ``(scope, field)`` has one entry in :data:`FIELDS`: whether it takes a mode index, which
modes it accepts, and the handler that applies a column of sampled values to the batch.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..equipment.effective_mass import EffectiveMassUnit, residual_from_rigid
from ..equipment.rigid import RIGID_DOFS, rigid_mass_matrix
from ..errors import InputError
from ..model import CoupledSystem, EquipmentUnit

MODES = ("factor", "value", "offset_db")
_RE = re.compile(r"^(?:(carrier)|unit:(?P<unit>[^.\[\]]+)|(excitation))\.(?P<field>[a-z_]+)(?:\[(?P<idx>[^\]]*)\])?$")


@dataclass(frozen=True)
class Target:
    """A parsed parameter target."""

    scope: str  # "carrier" | "unit" | "excitation"
    field: str
    unit: str | None = None
    modes: tuple[int, ...] | None = None  # 0-based mode indices; None = not indexed / all


@dataclass(frozen=True)
class Binding:
    """A parameter column bound to its target: ``values[:, column]`` drives ``target``."""

    name: str
    target: Target
    mode: str


class _Batch:
    """Working arrays of one chunk of S samples, filled by the field handlers (in place)."""

    def __init__(self, system: CoupledSystem, S: int, with_shapes: bool):
        car = system.carrier
        self.S = S
        self.fn = np.broadcast_to(car.natural_frequency_hz, (S, car.n_modes)).copy()
        self.damp = np.broadcast_to(car.damping, (S, car.n_modes)).copy()
        self.phi = np.broadcast_to(car.mode_shapes, (S,) + car.mode_shapes.shape[-2:]).copy() if with_shapes else None
        self.stiff = np.ones(S)
        self.psd_scale = np.ones(S)
        self.units = {u.name: u for u in system.units if isinstance(u, EquipmentUnit)}  # modal units
        self.umass_dir = {}  # name -> (S, n, d) factors on the effective mass per direction
        self.rigid = {}  # name -> {"mass", "cg", "inertia", "scale"} per sample (effective-mass-table units)
        self.mass_changed = set()  # units whose residual must follow their masses
        self.ufn = {n: np.broadcast_to(u.natural_frequency_hz, (S, u.n_modes)).copy() for n, u in self.units.items()}
        self.uxi = {n: np.broadcast_to(u.damping_ratio, (S, u.n_modes)).copy() for n, u in self.units.items()}
        self.umass = {n: np.ones((S, u.n_modes)) for n, u in self.units.items()}  # factors on effective mass
        self.umb = {n: np.ones(S) for n in self.units}  # factors on the residual mass
        self.q_to_damp = (lambda q: 0.5 / q) if car.damping_model == "viscous" else (lambda q: 1.0 / q)
        self.acoustic = next((s for s in system.excitation.sources if s.kind == "acoustic"), None)
        self.ac_scale = None  # (S,) factor on the acoustic PSD, when an acoustic_level parameter acts
        self.sound_speed = None  # (S,) [m/s], when a sound_speed parameter acts


def _apply(arr: np.ndarray, cols, v: np.ndarray, mode: str, transform=None):
    """arr (S, n[, ...]) in place; v (S,)."""
    if transform is not None:
        v = transform(v)
    vv = v.reshape((-1,) + (1,) * (arr.ndim - 1))
    if mode == "value":
        arr[:, list(cols)] = vv
    else:  # factor
        arr[:, list(cols)] *= vv


def _q(arr, t: Target, v, mode, q_to_damp):
    """Q: a value sets the damping 1/(2Q) (1/Q hysteretic); a factor k on Q divides the damping by k."""
    if mode == "value":
        _apply(arr, t.modes, v, "value", q_to_damp)
    else:
        _apply(arr, t.modes, v, "factor", lambda x: 1.0 / x)


def _excitation_level(w: _Batch, b: Binding, v):
    w.psd_scale *= 10.0 ** (v / 10.0) if b.mode == "offset_db" else v


def _acoustic_source(w: _Batch, b: Binding):
    if w.acoustic is None:
        raise InputError(f"parameter {b.name!r}: target excitation.{b.target.field} needs an acoustic source "
                         "([excitation.acoustic]); the excitation has none")
    return w.acoustic


def _acoustic_level(w: _Batch, b: Binding, v):
    src = _acoustic_source(w, b)
    if w.ac_scale is None:
        w.ac_scale = np.full(w.S, float(src.scale))
    if b.mode == "offset_db":
        w.ac_scale = w.ac_scale * 10.0 ** (v / 10.0)
    elif b.mode == "value":
        w.ac_scale = np.array(v, dtype=float)
    else:
        w.ac_scale = w.ac_scale * v


def _sound_speed(w: _Batch, b: Binding, v):
    src = _acoustic_source(w, b)
    if w.sound_speed is None:
        w.sound_speed = np.full(w.S, src.field.sound_speed_m_s)
    w.sound_speed = np.array(v, dtype=float) if b.mode == "value" else w.sound_speed * v


def _carrier_stiffness(w: _Batch, b: Binding, v):
    w.stiff *= v


def _carrier_frequency(w: _Batch, b: Binding, v):
    _apply(w.fn, b.target.modes, v, b.mode)


def _carrier_damping(w: _Batch, b: Binding, v):
    _apply(w.damp, b.target.modes, v, b.mode)


def _carrier_q(w: _Batch, b: Binding, v):
    _q(w.damp, b.target, v, b.mode, w.q_to_damp)


def _carrier_shape(w: _Batch, b: Binding, v):
    _apply(w.phi, b.target.modes, v, "factor")


def _unit_frequency(w: _Batch, b: Binding, v):
    _apply(w.ufn[b.target.unit], b.target.modes, v, b.mode)


def _unit_damping(w: _Batch, b: Binding, v):
    _apply(w.uxi[b.target.unit], b.target.modes, v, b.mode)


def _unit_q(w: _Batch, b: Binding, v):
    _q(w.uxi[b.target.unit], b.target, v, b.mode, lambda q: 0.5 / q)


def _unit_mass(w: _Batch, b: Binding, v):
    n = b.target.unit
    w.mass_changed.add(n)
    if b.mode == "value":
        meff0 = np.sum(w.units[n].participation**2, axis=-1)
        for i in b.target.modes:
            w.umass[n][:, i] = v / meff0[i]
    else:
        _apply(w.umass[n], b.target.modes, v, "factor")


def _dof_column(u, dof: str) -> int:
    """Column of the unit DOF whose label ends in ``.<dof>`` (or is ``dof``)."""
    for j, label in enumerate(u.reference_dofs):
        if str(label).rsplit(".", 1)[-1] == dof:
            return j
    raise InputError(f"unit {u.name!r}: no unit DOF along {dof!r}; its DOFs are {list(u.reference_dofs)}")


def _unit_mass_dir(dof: str):
    def handler(w: _Batch, b: Binding, v):
        n = b.target.unit
        u = w.units[n]
        j = _dof_column(u, dof)
        w.mass_changed.add(n)
        fac = w.umass_dir.setdefault(n, np.ones((w.S, u.n_modes, u.n_dof)))
        if b.mode == "value":
            l0 = np.broadcast_to(u.participation, (w.S, u.n_modes, u.n_dof))
            for i in b.target.modes:
                if np.any(l0[:, i, j] == 0):
                    raise InputError(f"parameter {b.name!r}: mode {i + 1} of unit {n!r} has no participation along "
                                     f"{dof!r}; a 'value' of its effective mass needs a nonzero L_n,{dof}")
                fac[:, i, j] = v / l0[:, i, j] ** 2
        else:
            for i in b.target.modes:
                fac[:, i, j] *= v
    return handler


def _rigid_work(w: _Batch, n: str) -> dict:
    u = w.units[n]
    if n not in w.rigid:
        rb = u.rigid_body
        w.rigid[n] = {"scale": np.ones(w.S),
                      "mass": None if rb is None else np.full(w.S, rb.mass_kg),
                      "cg": None if rb is None else np.broadcast_to(rb.cg_m, (w.S, 3)).copy(),
                      "inertia": None if rb is None else np.broadcast_to(rb.inertia_kg_m2, (w.S, 3, 3)).copy()}
    w.mass_changed.add(n)
    return w.rigid[n]


def _unit_rigid_mass(w: _Batch, b: Binding, v):
    n = b.target.unit
    r = _rigid_work(w, n)
    u = w.units[n]
    nominal = u.rigid_body.mass_kg if u.rigid_body is not None else float(u.rigid_mass_full[0, 0])
    r["scale"] = v / nominal if b.mode == "value" else r["scale"] * v


def _unit_cg(axis: int):
    def handler(w: _Batch, b: Binding, v):
        n = b.target.unit
        r = _rigid_work(w, n)
        if b.mode == "value":
            r["cg"][:, axis] = v
        else:
            ref = w.units[n].reference_m[axis]
            r["cg"][:, axis] = ref + (r["cg"][:, axis] - ref) * v
    return handler


def _unit_inertia(w: _Batch, b: Binding, v):
    r = _rigid_work(w, b.target.unit)
    r["inertia"] *= v[:, None, None]


def _unit_inertia_axis(axis: int):
    def handler(w: _Batch, b: Binding, v):
        r = _rigid_work(w, b.target.unit)
        r["inertia"][:, axis, axis] = v if b.mode == "value" else r["inertia"][:, axis, axis] * v
    return handler


def _rigid_sample_matrix(w: _Batch, n: str) -> np.ndarray:
    """Rigid mass over the unit DOFs per sample (S, d, d), from the sampled mass, CG, inertia."""
    u = w.units[n]
    r = w.rigid.get(n)
    sel = list(u.dof_selection)
    if r is None:
        m6 = np.broadcast_to(u.rigid_mass_full, (w.S, 6, 6))
    elif u.rigid_body is None:
        m6 = u.rigid_mass_full * r["scale"][:, None, None]
    else:
        eig = np.linalg.eigvalsh(r["inertia"])
        bad = np.flatnonzero(eig[:, 0] <= 0)
        if bad.size:
            raise InputError(f"sample {int(bad[0])}: inertia of unit {n!r} not positive definite (smallest eigenvalue "
                             f"{eig[bad[0], 0]:.6g} kg m^2); check the bounds of its inertia parameters")
        m6 = rigid_mass_matrix(r["mass"] * r["scale"], r["cg"], r["inertia"] * r["scale"][:, None, None],
                               u.reference_m)
    return m6[:, sel][:, :, sel]


def _unit_residual_mass(w: _Batch, b: Binding, v):
    n = b.target.unit
    if b.mode == "value":
        u = w.units[n]
        mb0 = float(u.residual_mass[0, 0]) if u.n_dof == 1 else None
        if mb0 is None or mb0 == 0:
            raise InputError(f"parameter {b.name!r}: residual_mass 'value' needs a 1-DOF unit with m_B > 0")
        w.umb[n] = v / mb0
    else:
        w.umb[n] = w.umb[n] * v


@dataclass(frozen=True)
class Field:
    """What a target ``scope.field`` accepts and how a column of sampled values is applied."""

    indexed: bool  # takes a mode index [i|*]
    modes: tuple[str, ...]  # accepted parameter modes
    apply: Callable[[_Batch, Binding, np.ndarray], None]


#: (scope, field) -> Field: the whole vocabulary of targets (see the module docstring)
FIELDS: dict[tuple[str, str], Field] = {
    ("carrier", "stiffness"): Field(False, ("factor",), _carrier_stiffness),
    ("carrier", "frequency"): Field(True, ("factor", "value"), _carrier_frequency),
    ("carrier", "damping"): Field(True, ("factor", "value"), _carrier_damping),
    ("carrier", "q"): Field(True, ("factor", "value"), _carrier_q),
    ("carrier", "shape"): Field(True, ("factor",), _carrier_shape),
    ("unit", "frequency"): Field(True, ("factor", "value"), _unit_frequency),
    ("unit", "damping"): Field(True, ("factor", "value"), _unit_damping),
    ("unit", "q"): Field(True, ("factor", "value"), _unit_q),
    ("unit", "mass"): Field(True, ("factor", "value"), _unit_mass),
    ("unit", "residual_mass"): Field(False, ("factor", "value"), _unit_residual_mass),
    **{("unit", f"mass_{d}"): Field(True, ("factor", "value"), _unit_mass_dir(d)) for d in RIGID_DOFS},
    ("unit", "rigid_mass"): Field(False, ("factor", "value"), _unit_rigid_mass),
    **{("unit", f"cg_{a}"): Field(False, ("factor", "value"), _unit_cg(i)) for i, a in enumerate("xyz")},
    ("unit", "inertia"): Field(False, ("factor",), _unit_inertia),
    **{("unit", f"inertia_{a}{a}"): Field(False, ("factor", "value"), _unit_inertia_axis(i))
       for i, a in enumerate("xyz")},
    ("excitation", "level"): Field(False, ("factor", "value", "offset_db"), _excitation_level),
    ("excitation", "acoustic_level"): Field(False, ("factor", "value", "offset_db"), _acoustic_level),
    ("excitation", "sound_speed"): Field(False, ("factor", "value"), _sound_speed),
}


def parse_target(target: str, system: CoupledSystem) -> Target:
    """Parse and check a target string against the nominal system (see the module docstring).

    Raises
    ------
    InputError
        Naming the target and what was expected.
    """
    if not isinstance(target, str):
        raise InputError(f"target {target!r}: expected a string such as 'unit:MEPED.frequency[2]'")
    m = _RE.match(target.strip())
    if not m:
        raise InputError(
            f"target {target!r}: not understood; expected 'carrier.<field>[i|*]', "
            "'unit:<NAME>.<field>[i|*]' or 'excitation.level'"
        )
    field = m.group("field")
    idx = m.group("idx")
    if m.group(1):
        scope, unit, n = "carrier", None, system.carrier.n_modes
    elif m.group("unit") is not None:
        scope, unit = "unit", m.group("unit")
        units = {u.name: u for u in system.units}
        if unit not in units:
            raise InputError(f"target {target!r}: unit {unit!r} is not in the study; units are {list(units)}")
        n = units[unit].n_modes
    else:
        scope, unit, n = "excitation", None, 0
        if field in ("acoustic_level", "sound_speed") and not any(
                s.kind == "acoustic" for s in system.excitation.sources):
            raise InputError(f"target {target!r}: the excitation has no acoustic source; excitation.{field} needs "
                             "[excitation.acoustic]")
    spec = FIELDS.get((scope, field))
    if spec is None:
        known = sorted(f for sc, f in FIELDS if sc == scope)
        raise InputError(f"target {target!r}: field {field!r} unknown for {scope}; expected one of {known}")
    if scope == "unit":
        _check_unit_field(target, units[unit], field)
    if not spec.indexed:
        if idx is not None:
            raise InputError(f"target {target!r}: {scope}.{field} takes no mode index")
        return Target(scope, field, unit, None)
    if idx is None or idx.strip() == "*":
        return Target(scope, field, unit, tuple(range(n)))
    try:
        i = int(idx)
    except ValueError:
        raise InputError(f"target {target!r}: mode index {idx!r}; expected an integer 1..{n} or '*'") from None
    if not 1 <= i <= n:
        raise InputError(f"target {target!r}: mode index {i} out of range; expected 1..{n}")
    return Target(scope, field, unit, (i - 1,))


#: unit fields that need an effective-mass-table unit (its rigid mass), and those that need its
#: mass, CG and inertia (not a 6 x 6 matrix)
_RIGID_FIELDS = ("rigid_mass", "cg_x", "cg_y", "cg_z", "inertia", "inertia_xx", "inertia_yy", "inertia_zz")


def _check_unit_field(target: str, u, field: str) -> None:
    """Refuse a target the unit's kind does not have (naming the kind and what it has)."""
    if not isinstance(u, EquipmentUnit):
        raise InputError(f"target {target!r}: unit {u.name!r} is a {type(u).__name__} (no modal data); it takes no "
                         "parameter targets (fit it to a modal unit to sample it)")
    if field in _RIGID_FIELDS:
        if not isinstance(u, EffectiveMassUnit):
            raise InputError(f"target {target!r}: unit {u.name!r} has no rigid-body data; {field} needs a unit of kind "
                             "'effective_mass_table' (use unit:NAME.mass or residual_mass)")
        if field != "rigid_mass" and u.rigid_body is None:
            raise InputError(f"target {target!r}: unit {u.name!r} gives its rigid mass as a 6 x 6 matrix; {field} "
                             "needs mass_kg, cg_m and inertia_kg_m2")
    if field.startswith("mass_"):
        _dof_column(u, field.removeprefix("mass_"))


def check_mode(target: Target, mode: str, label: str = "parameter") -> None:
    if mode not in MODES:
        raise InputError(f"{label}.mode: {mode!r}; expected one of {MODES}")
    allowed = FIELDS[target.scope, target.field].modes
    if mode not in allowed:
        what = "unit:<NAME>" if target.scope == "unit" else target.scope
        if mode == "offset_db":
            raise InputError(f"{label}.mode: 'offset_db' applies to excitation.level only (and to "
                             f"excitation.acoustic_level), not {target.field!r}")
        raise InputError(f"{label}.mode: {what}.{target.field} takes mode {' or '.join(map(repr, allowed))}, "
                         f"not {mode!r}")


def bind(system: CoupledSystem, names, targets, modes) -> tuple[Binding, ...]:
    out = []
    for name, t, mode in zip(names, targets, modes):
        tgt = parse_target(t, system) if isinstance(t, str) else t
        check_mode(tgt, mode, f"parameter {name!r}")
        out.append(Binding(name, tgt, mode))
    return tuple(out)


def apply_samples(system: CoupledSystem, bindings, values) -> tuple[CoupledSystem, np.ndarray]:
    """Batched system for the sample rows ``values`` (S, n_params) and the PSD scale (S,).

    Returns
    -------
    system : CoupledSystem whose carrier and units carry a leading sample axis of length S; all
        other fields (``use_residual``, ``damped_residual``, the excitation) are the nominal's
    psd_scale : (S,) factor on every input PSD (excitation.level parameters); the response is
        linear, so outputs PSDs are scaled by it after the solve.
    """
    values = np.asarray(values, dtype=float)
    if values.ndim != 2 or values.shape[1] != len(bindings):
        raise InputError(f"sample values: shape {values.shape}; expected (n_samples, {len(bindings)})")
    for b in bindings:
        check_mode(b.target, b.mode, f"parameter {b.name!r}")
    work = _Batch(system, values.shape[0], any((b.target.scope, b.target.field) == ("carrier", "shape")
                                               for b in bindings))
    # 'value' parameters first, then the factors (which commute): independent of the order
    for j in sorted(range(len(bindings)), key=lambda j: bindings[j].mode != "value"):
        b = bindings[j]
        FIELDS[b.target.scope, b.target.field].apply(work, b, values[:, j])

    for name, arr, bad in (("carrier frequency", work.fn, work.fn <= 0), ("carrier damping", work.damp, work.damp < 0)):
        if np.any(bad):
            i = int(np.argwhere(bad)[0, 0])
            raise InputError(f"sample {i}: {name} out of physical range ({arr[i].min():.6g}); check the bounds")
    car = system.carrier
    g_res = car.residual_compliance() if system.use_residual else None
    stiff = work.stiff[:, None, None]
    new_car = replace(
        car,
        natural_frequency_hz=work.fn * np.sqrt(work.stiff)[:, None],
        damping=work.damp,
        mode_shapes=car.mode_shapes if work.phi is None else work.phi,
        # G scales with the residual: it is the size against which the residual (rounding noise
        # for a complete modal base) is judged
        static_compliance=None if g_res is None or car.static_compliance is None else car.static_compliance / stiff,
        residual=None if g_res is None else g_res / stiff,
    )
    new_units = []
    for u0 in system.units:
        name = u0.name
        if name not in work.units:  # not modal: no targets, unchanged
            new_units.append(u0)
            continue
        u = work.units[name]
        ln = u.participation * np.sqrt(work.umass[name])[..., None]
        if name in work.umass_dir:
            ln = ln * np.sqrt(work.umass_dir[name])
        mb = u.residual_mass * work.umb[name][:, None, None]
        if isinstance(u, EffectiveMassUnit) and name in work.mass_changed:
            # the rigid mass is weighed: the residual takes up every change
            mb = residual_from_rigid(_rigid_sample_matrix(work, name), ln, clip=True) * work.umb[name][:, None, None]
        elif u.n_dof == 1 and u.total_mass_kg is not None:
            dm = np.sum(u.participation[..., 0] ** 2) - np.sum(ln[..., 0] ** 2, axis=-1)  # (S,)
            mb = np.maximum(mb + dm[:, None, None], 0.0)
        new_units.append(replace(u, natural_frequency_hz=work.ufn[name], damping_ratio=work.uxi[name],
                                 participation=ln, residual_mass=mb))
    out = replace(system, carrier=new_car, units=tuple(new_units))
    if work.acoustic is not None and np.any(work.psd_scale != 1.0):
        # the returned psd_scale multiplies the whole response: divide it out of the acoustic
        # path, so that excitation.level acts on the mechanical (base, force) path only
        base = np.full(work.S, float(work.acoustic.scale)) if work.ac_scale is None else work.ac_scale
        work.ac_scale = base / work.psd_scale
    if work.ac_scale is not None or work.sound_speed is not None:
        bad = None if work.sound_speed is None else np.flatnonzero(~(work.sound_speed > 0))
        if bad is not None and bad.size:
            raise InputError(f"sample {int(bad[0])}: sound speed {work.sound_speed[bad[0]]!r} m/s out of physical "
                             "range; check the bounds")
        src = replace(work.acoustic, scale=work.acoustic.scale if work.ac_scale is None else work.ac_scale,
                      sound_speed_m_s=work.sound_speed)
        exc = replace(system.excitation, sources=tuple(src if s is work.acoustic else s
                                                       for s in system.excitation.sources))
        out = replace(out, excitation=exc)
    return out, work.psd_scale
