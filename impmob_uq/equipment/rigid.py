"""Rigid-body kinematics and mass of an equipment unit about its reference point.

DOF order of a point's motion: ``x, y, z, rx, ry, rz`` (:data:`RIGID_DOFS`), translations [m]
and right-handed rotations [rad] about the axes. A rigid body with the motion (u0, theta) of its
reference point O moves a point P by ``u_P = u0 + theta x (P - O)`` and rotates it by theta
(small motions), so the six DOFs of P are ``T_P @ [u0, theta]`` with ``T_P = [[I, -[r]x], [0, I]]``,
``r = P - O`` and ``[r]x`` the cross-product matrix.

The kinetic energy of the body's mass elements, each moving with ``u0 + theta x r``, gives its
6 x 6 mass matrix about O (:func:`rigid_mass_matrix`):
``[[m I, -m [c]x], [m [c]x, J_O]]`` with c = CG - O and ``J_O = J_CG + m (|c|^2 I - c c^T)``
(the parallel-axis theorem), J the inertia tensor ``sum m (|d|^2 I - d d^T)``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import InputError, ShapeError

#: the six rigid-body DOFs of a point, in this order
RIGID_DOFS = ("x", "y", "z", "rx", "ry", "rz")
#: feet closer than this fraction of the largest foot distance coincide
COINCIDENT_FEET = 1e-9


def dof_indices(dofs: Sequence[str], what: str = "dofs") -> list[int]:
    """Positions of DOF names in :data:`RIGID_DOFS` (distinct, known names), e.g. ``["z", "rx"]`` -> [2, 3]."""
    dofs = [dofs] if isinstance(dofs, str) else list(dofs)
    bad = [d for d in dofs if d not in RIGID_DOFS]
    if bad or not dofs:
        raise InputError(f"{what}: {dofs!r}; expected a non-empty subset of {list(RIGID_DOFS)}")
    if len(set(dofs)) != len(dofs):
        raise InputError(f"{what}: {dofs!r} repeats a DOF; expected distinct DOFs")
    return [RIGID_DOFS.index(d) for d in dofs]


def cross_matrix(r) -> np.ndarray:
    """``[r]x`` with ``[r]x v = r x v``, shape (..., 3, 3)."""
    r = np.asarray(r, dtype=float)
    z = np.zeros(r.shape[:-1])
    x, y, w = r[..., 0], r[..., 1], r[..., 2]
    return np.stack([np.stack([z, -w, y], -1), np.stack([w, z, -x], -1), np.stack([-y, x, z], -1)], -2)


def _point(name: str, value, allow_2d: bool = True) -> np.ndarray:
    p = np.asarray(value, dtype=float)
    if p.shape == (2,) and allow_2d:
        p = np.array([p[0], p[1], 0.0])
    if p.shape != (3,) or not np.all(np.isfinite(p)):
        raise ShapeError(f"{name}: {value!r}; expected a point [x, y, z] of finite numbers [m]")
    return p


def point_transformation(point_m, reference_m) -> np.ndarray:
    """T_P (6, 6): the six DOFs of the point per rigid-body motion of the reference point."""
    r = _point("point_m", point_m) - _point("reference_m", reference_m)
    t = np.eye(6)
    t[:3, 3:] = -cross_matrix(r)
    return t


def rigid_transformation(points_m, reference_m, dofs_per_point=None, *, names=None) -> np.ndarray:
    """Rigid-body transformation of several points about a reference point.

    Parameters
    ----------
    points_m : (k_p, 3) or (k_p, 2) [m]
        The points (feet); 2-D points get z = 0.
    reference_m : (3,) [m]
        The reference point O.
    dofs_per_point : sequence of DOF-name sequences, optional
        Which of ``x, y, z, rx, ry, rz`` each point is attached by (default all six).
    names : sequence of str, optional
        Point names for the messages.

    Returns
    -------
    (k, 6) array: rows are the attached DOFs of every point in order (k = total attached DOFs),
    columns the reference point's ``x, y, z, rx, ry, rz``.

    Raises
    ------
    InputError
        Two points that coincide (names them and the distance), unknown DOF names.
    """
    pts = np.asarray(points_m, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3) or len(pts) == 0:
        raise ShapeError(f"points_m: shape {pts.shape}; expected (n_points, 3) [m]")
    if pts.shape[1] == 2:
        pts = np.column_stack([pts, np.zeros(len(pts))])
    names = [f"point {i}" for i in range(len(pts))] if names is None else list(names)
    if not np.all(np.isfinite(pts)):
        raise InputError("points_m: non-finite coordinates; expected finite positions [m]")
    size = max(float(np.max(np.linalg.norm(pts - pts.mean(axis=0), axis=1))), 1e-300)
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            dist = float(np.linalg.norm(pts[i] - pts[j]))
            if dist <= COINCIDENT_FEET * size or dist == 0.0:
                raise InputError(f"feet {names[i]!r} and {names[j]!r}: position_m {pts[i].tolist()} and "
                                 f"{pts[j].tolist()} coincide (distance {dist:.3g} m); expected distinct feet")
    if dofs_per_point is None:
        dofs_per_point = [RIGID_DOFS] * len(pts)
    if len(dofs_per_point) != len(pts):
        raise ShapeError(f"dofs_per_point: {len(dofs_per_point)} entries for {len(pts)} points")
    rows = []
    for p, dofs, nm in zip(pts, dofs_per_point, names):
        rows.append(point_transformation(p, reference_m)[dof_indices(dofs, f"{nm}.dofs")])
    return np.vstack(rows)


def check_inertia(name: str, inertia, *, allow_semidefinite: bool = False) -> np.ndarray:
    """A symmetric positive definite 3 x 3 inertia tensor [kg m^2] (3 values: its diagonal).

    Raises
    ------
    InputError
        Not symmetric, not positive definite (names the smallest eigenvalue), or principal
        moments that violate the triangle inequality I1 + I2 >= I3 of any real body.
    """
    j = np.asarray(inertia, dtype=float)
    if j.shape == (3,):
        j = np.diag(j)
    if j.shape != (3, 3) or not np.all(np.isfinite(j)):
        raise ShapeError(f"{name}: {np.asarray(inertia).tolist()!r}; expected a 3 x 3 inertia tensor (or its 3 "
                         "diagonal values) [kg m^2]")
    scale = max(float(np.max(np.abs(j))), 1e-300)
    if np.max(np.abs(j - j.T)) > 1e-9 * scale:
        raise InputError(f"{name}: not symmetric ({j.tolist()}); expected a symmetric inertia tensor [kg m^2]")
    j = 0.5 * (j + j.T)
    eig = np.linalg.eigvalsh(j)
    if eig[0] < 0 or (eig[0] <= 1e-12 * scale and not allow_semidefinite):
        raise InputError(f"{name}: not positive definite (smallest eigenvalue {eig[0]:.6g} kg m^2); expected a "
                         "symmetric positive definite inertia tensor about the CG")
    if eig[0] + eig[1] < eig[2] * (1 - 1e-9):
        raise InputError(f"{name}: principal moments {eig.tolist()} kg m^2 violate I1 + I2 >= I3; no real body has "
                         "this inertia (check the products of inertia' sign convention: J_xy = -sum m x y)")
    return j


def rigid_mass_matrix(mass_kg, cg_m, inertia_kg_m2, reference_m) -> np.ndarray:
    """6 x 6 rigid mass matrix about the reference point [kg, kg m, kg m^2] (see the module docstring).

    Vectorized: ``mass_kg`` (...), ``cg_m`` (..., 3), ``inertia_kg_m2`` (..., 3, 3) about the CG,
    ``reference_m`` (3,); returns (..., 6, 6). Inputs are not checked here (see
    :class:`RigidBody`).
    """
    m = np.asarray(mass_kg, dtype=float)
    c = np.asarray(cg_m, dtype=float) - np.asarray(reference_m, dtype=float)
    j = np.asarray(inertia_kg_m2, dtype=float)
    lead = np.broadcast_shapes(m.shape, c.shape[:-1], j.shape[:-2])
    m = np.broadcast_to(m, lead)
    c = np.broadcast_to(c, lead + (3,))
    cx = cross_matrix(c)
    eye = np.eye(3)
    out = np.zeros(lead + (6, 6))
    out[..., :3, :3] = m[..., None, None] * eye
    out[..., :3, 3:] = -m[..., None, None] * cx
    out[..., 3:, :3] = m[..., None, None] * cx
    cc = np.einsum("...i,...j->...ij", c, c)
    out[..., 3:, 3:] = j + m[..., None, None] * (np.einsum("...i,...i->...", c, c)[..., None, None] * eye - cc)
    return out


@dataclass(frozen=True)
class RigidBody:
    """Mass, CG and inertia about the CG of a unit (its rigid mass).

    Parameters
    ----------
    mass_kg : float [kg], > 0
    cg_m : (3,) [m]
        Centre of gravity, in the frame of the reference point and the feet.
    inertia_kg_m2 : (3, 3) or (3,) [kg m^2]
        Inertia tensor about the CG, ``J = sum m (|d|^2 I - d d^T)`` (products of inertia
        J_xy = -sum m x y); 3 values are its diagonal. Symmetric positive definite.
    """

    mass_kg: float
    cg_m: np.ndarray
    inertia_kg_m2: np.ndarray

    def __post_init__(self):
        m = float(self.mass_kg)
        if not np.isfinite(m) or m <= 0:
            raise InputError(f"mass_kg: {self.mass_kg!r}; expected a finite mass > 0 kg")
        cg = _point("cg_m", self.cg_m, allow_2d=False)
        j = check_inertia("inertia_kg_m2", self.inertia_kg_m2)
        cg.setflags(write=False)
        j.setflags(write=False)
        object.__setattr__(self, "mass_kg", m)
        object.__setattr__(self, "cg_m", cg)
        object.__setattr__(self, "inertia_kg_m2", j)

    def mass_matrix(self, reference_m) -> np.ndarray:
        """The 6 x 6 rigid mass matrix about ``reference_m`` (:func:`rigid_mass_matrix`)."""
        return rigid_mass_matrix(self.mass_kg, self.cg_m, self.inertia_kg_m2, _point("reference_m", reference_m))
