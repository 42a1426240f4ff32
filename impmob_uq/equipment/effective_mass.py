"""A unit from a 6-DOF modal effective-mass table about its reference point.

What a unit supplier delivers: per fixed-interface mode its frequency, damping (or Q) and the
1 x 6 participation vector L_n about the unit's reference point O ([kg^1/2] for x, y, z,
[kg^1/2 m] for rx, ry, rz; the effective-mass matrix of the mode is L_n^T L_n), and the unit's
rigid mass (mass, CG and inertia about the CG, or the 6 x 6 matrix about O). The residual
mass of the modes not given is ``m_B = M_rigid - sum_n L_n^T L_n`` (it must be positive
semi-definite), and the apparent mass is Eq. (16) over the unit DOFs.

The unit DOFs are a subset of ``x, y, z, rx, ry, rz`` (``dofs``): the sub-matrices of M_rigid
and the columns of L_n on them. DOFs left out are held at rest (their motion is zero), which
is what a carrier that moves along the listed DOFs only imposes (e.g. a plate: z, rx, ry).

On one point the unit DOFs are the carrier DOFs ``"<point>.<dof>"``. On several feet (its base
rigid) the feet's DOFs follow the reference point's motion through the rigid-body
transformation T (:func:`~impmob_uq.equipment.rigid.rigid_transformation`), the unit's DOFs are
``"<unit>.<dof>"`` and the carrier DOFs ``"<point>.<dof>"`` of each foot (point
``"<unit>.<foot>"`` by default).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..errors import InputError, ShapeError
from ..model import EquipmentUnit
from .rigid import RIGID_DOFS, RigidBody, _point, dof_indices, rigid_transformation

#: a residual eigenvalue above -this x max |M_rigid| is rounding (set to zero)
RESIDUAL_TOLERANCE = 1e-9


@dataclass(frozen=True)
class Foot:
    """One foot of a unit: ``name``, ``position_m`` [m] (x, y[, z]), the DOFs it is attached by,
    and the carrier point it sits on (default ``"<unit>.<name>"``)."""

    name: str
    position_m: Any
    dofs: tuple[str, ...] = ("x", "y", "z")
    point: str | None = None


@dataclass(frozen=True)
class EffectiveMassUnit(EquipmentUnit):
    """An :class:`~impmob_uq.model.EquipmentUnit` made from an effective-mass table, which keeps
    how its rigid mass was given, so that uncertain mass, CG and inertia can be resampled with
    the residual mass taking up the change (:mod:`impmob_uq.uq.apply`).

    Extra attributes: ``rigid_body`` (:class:`~impmob_uq.equipment.rigid.RigidBody` or None),
    ``rigid_mass_full`` (6, 6) the nominal rigid mass about ``reference_m`` [m], ``dof_selection``
    (indices of the unit DOFs in ``x, y, z, rx, ry, rz``).
    """

    rigid_body: RigidBody | None = None
    rigid_mass_full: np.ndarray | None = None
    reference_m: np.ndarray | None = None
    dof_selection: tuple[int, ...] = ()


def residual_from_rigid(rigid_mass, participation, *, name: str = "unit", dofs: Sequence[str] = (),
                        clip: bool = False) -> np.ndarray:
    """``m_B = M_rigid - sum_n L_n^T L_n`` over the unit DOFs, checked positive semi-definite.

    Parameters
    ----------
    rigid_mass : (..., d, d) [kg, kg m, kg m^2]
    participation : (..., n, d) [kg^1/2, kg^1/2 m]
    clip : bool
        Set negative eigenvalues to zero instead of raising (sampled masses, the analogue of the
        1-DOF residual floored at zero).

    Raises
    ------
    InputError
        "effective masses exceed the rigid mass", with the offending eigenvalue and direction.
    """
    m = np.asarray(rigid_mass, dtype=float)
    ln = np.asarray(participation, dtype=float)
    mb = m - np.einsum("...ni,...nj->...ij", ln, ln)
    mb = 0.5 * (mb + np.swapaxes(mb, -1, -2))
    lam, vec = np.linalg.eigh(mb)
    scale = np.max(np.abs(m), axis=(-2, -1), keepdims=True)[..., 0]
    bad = lam < -RESIDUAL_TOLERANCE * scale
    if np.any(bad) and not clip:
        at = tuple(int(i) for i in np.argwhere(bad)[0])
        direction = vec[at[:-1] + (slice(None), at[-1])]
        direction = np.round(direction * np.sign(direction[np.argmax(np.abs(direction))]), 4) + 0.0
        labels = list(dofs) if len(dofs) == mb.shape[-1] else list(range(mb.shape[-1]))
        raise InputError(
            f"{name}: effective masses exceed the rigid mass: M_rigid - sum L_n^T L_n has the eigenvalue "
            f"{lam[at]:.6g} (direction {dict(zip(labels, direction.tolist()))} over the DOFs "
            f"{labels}); expected positive semi-definite (check the participation factors [kg^1/2, kg^1/2 m], their "
            "reference point and the rigid mass)")
    if np.any(lam < 0):
        mb = np.einsum("...ik,...k,...jk->...ij", vec, np.maximum(lam, 0.0), vec)
    return mb


def _damping(name, n, damping_ratio, q):
    if (damping_ratio is None) == (q is None):
        raise InputError(f"unit {name!r}: give one of damping_ratio or q (scalar or one per mode)")
    key, val = ("q", q) if q is not None else ("damping", damping_ratio)
    v = np.broadcast_to(np.asarray(val, dtype=float), (n,)) if np.ndim(val) == 0 else np.asarray(val, dtype=float)
    if v.shape != (n,):
        raise ShapeError(f"unit {name!r}.{key}: {len(v)} values for {n} modes; expected one value or one per mode")
    if not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise InputError(f"unit {name!r}.{key}: {v.tolist()}; expected values > 0")
    return 0.5 / v if key == "q" else v


def effective_mass_unit(name: str, frequency_hz, participation, *, damping_ratio=None, q=None,
                        rigid_body: RigidBody | None = None, rigid_mass_matrix=None, reference_m=(0.0, 0.0, 0.0),
                        dofs: Sequence[str] = RIGID_DOFS, feet: Sequence[Foot] | None = None,
                        point: str | None = None, mode_labels=None) -> EffectiveMassUnit:
    """Build a unit from a 6-DOF effective-mass table (module docstring).

    Parameters
    ----------
    name : str
    frequency_hz : (n,) [Hz]
        Fixed-interface natural frequencies (n = 0 allowed: a rigid unit).
    participation : (n, 6) [kg^1/2, kg^1/2 m]
        L_n about ``reference_m``, columns x, y, z, rx, ry, rz.
    damping_ratio, q : scalar or (n,)
        Viscous damping ratios, or Q = 1 / (2 xi); exactly one.
    rigid_body : RigidBody, or rigid_mass_matrix : (6, 6) [kg, kg m, kg m^2] about ``reference_m``
        Exactly one.
    reference_m : (3,) [m]
        The reference point O of L_n, of the rigid mass matrix and of the unit DOFs.
    dofs : subset of ``x, y, z, rx, ry, rz``
        The unit DOFs (the others held at rest).
    feet : sequence of Foot, optional
        The feet (positions in the frame of O and the CG); without feet the unit sits on one
        point whose DOFs are the unit DOFs.
    point : str, optional
        The carrier point of a unit without feet (default the unit name): DOFs ``"<point>.<dof>"``.
    mode_labels : sequence of str, optional

    Raises
    ------
    InputError
        Bad shapes or values (named), effective masses exceeding the rigid mass, a non-SPD
        inertia, feet that coincide or do not determine the unit DOFs.
    """
    nm = f"unit {name!r}"
    fn = np.atleast_1d(np.asarray(frequency_hz, dtype=float))
    n = fn.shape[0]
    if fn.ndim != 1 or not np.all(np.isfinite(fn)) or np.any(fn <= 0):
        raise InputError(f"{nm}.frequency_hz: {fn.tolist()!r}; expected frequencies > 0 Hz")
    if np.shape(participation) != (n, 6) and not (n == 0 and np.size(participation) == 0):
        raise ShapeError(f"{nm}.participation: shape {np.shape(participation)}; expected ({n}, 6) (one 1 x 6 vector "
                         "about the reference point per mode, columns x, y, z, rx, ry, rz)")
    ln = np.asarray(participation, dtype=float).reshape(n, 6)
    if not np.all(np.isfinite(ln)):
        raise InputError(f"{nm}.participation: non-finite values; expected finite numbers [kg^1/2, kg^1/2 m]")
    xi = _damping(name, n, damping_ratio, q)
    ref = _point(f"{nm}.reference_m", reference_m)
    if (rigid_body is None) == (rigid_mass_matrix is None):
        raise InputError(f"{nm}: give the rigid mass as one of rigid_body (mass, CG, inertia) or rigid_mass_matrix "
                         "(6 x 6 about the reference point)")
    if rigid_body is not None:
        m6 = rigid_body.mass_matrix(ref)
    else:
        m6 = np.asarray(rigid_mass_matrix, dtype=float)
        if m6.shape != (6, 6) or not np.all(np.isfinite(m6)):
            raise ShapeError(f"{nm}.rigid_mass_matrix: shape {m6.shape}; expected a finite 6 x 6 matrix about the "
                             "reference point [kg, kg m, kg m^2]")
        if np.max(np.abs(m6 - m6.T)) > 1e-9 * np.max(np.abs(m6)):
            raise InputError(f"{nm}.rigid_mass_matrix: not symmetric; expected a symmetric matrix")
        m6 = 0.5 * (m6 + m6.T)
        lam = np.linalg.eigvalsh(m6)
        if lam[0] <= 0:
            raise InputError(f"{nm}.rigid_mass_matrix: not positive definite (smallest eigenvalue {lam[0]:.6g}); "
                             "expected the symmetric positive definite mass matrix of a rigid body")
    sel = dof_indices(dofs, f"{nm}.dofs")
    dofs = [RIGID_DOFS[i] for i in sel]
    m_sel = m6[np.ix_(sel, sel)]
    l_sel = ln[:, sel]
    mb = residual_from_rigid(m_sel, l_sel, name=nm, dofs=dofs)
    total = rigid_body.mass_kg if rigid_body is not None else float(m6[0, 0])
    if feet:
        feet = [f if isinstance(f, Foot) else Foot(**f) for f in feet]
        names = [f.name for f in feet]
        if len(set(names)) != len(names):
            raise InputError(f"{nm}.feet: names {names} repeat; expected distinct foot names")
        t_full = rigid_transformation([_point(f"{nm}.feet {f.name!r}.position_m", f.position_m) for f in feet], ref,
                                      [list(f.dofs) for f in feet], names=names)
        attachment = t_full[:, sel]
        interface = [f"{f.point or f'{name}.{f.name}'}.{d}" for f in feet for d in f.dofs]
        refs = [f"{name}.{d}" for d in dofs]
        if np.linalg.matrix_rank(attachment) < len(sel):
            raise InputError(f"{nm}.feet: the feet {names} (DOFs {[list(f.dofs) for f in feet]}) do not determine "
                             f"the unit DOFs {dofs}; expected feet that carry every unit DOF (e.g. three feet not in "
                             "one line for rotations, or translations in each direction)")
    else:
        attachment, refs = None, None
        interface = [f"{point or name}.{d}" for d in dofs]
    m6.setflags(write=False)
    return EffectiveMassUnit(
        name=name, interface_dofs=tuple(interface), natural_frequency_hz=fn, damping_ratio=xi, participation=l_sel,
        residual_mass=mb, total_mass_kg=total, mode_labels=mode_labels, attachment=attachment, reference_dofs=refs,
        rigid_body=rigid_body, rigid_mass_full=m6, reference_m=ref, dof_selection=tuple(sel))
