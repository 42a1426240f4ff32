"""Craig-Bampton units: a supplier's reduced model on its boundary DOFs (issue 11).

A Craig-Bampton model of a unit has the boundary DOFs u_b (the interface, physical) and the
fixed-interface modal coordinates q (mass-normalized), with the reduced matrices

    M = [[M_bb, M_bq], [M_qb, I]],    K = [[K_bb, 0], [0, diag(omega_q^2)]]

(Craig & Bampton, AIAA J. 6(7), 1968; K_bb is the Guyan stiffness of the boundary, M_bq the
modal participation). With modal damping 2 xi_q omega_q on q and the boundary driven
harmonically (u_b, a_b = -omega^2 u_b), the modal equation gives
q = omega^2 M_qb u_b / (omega_q^2 - omega^2 + 2 j xi_q omega_q omega) and the boundary force is
F_b = (K_bb - omega^2 M_bb) u_b - omega^2 M_bq q, so the apparent mass F_b / a_b is

    M~(omega) = M_bb - K_bb / omega^2 + M_bq diag(omega^2 / (omega_q^2 - omega^2 + 2 j xi_q omega_q omega)) M_qb.

Since omega^2 / (omega_q^2 - omega^2 + 2 j xi omega_q omega) = T_q - 1 with T_q of Eq. (2), this is
Eq. (16) with L_q = (M_qb)_q (the rows of M_qb) and m_B = M_bb - M_bq M_qb, plus -K_bb / omega^2.
For a boundary on one point (six DOFs, or fewer, statically determinate) the constraint modes
are rigid-body motions and K_bb = 0: the unit is the paper's effective-mass unit
(:meth:`CraigBamptonModel.to_unit` gives an :class:`~impmob_uq.model.EquipmentUnit` without a
boundary stiffness, sampleable like any modal unit). On several points K_bb is not zero and the
unit keeps it (``EquipmentUnit.boundary_stiffness``).

:meth:`CraigBamptonModel.rigid_body_check` checks a delivery against its boundary geometry:
K_bb Phi_r = 0 (the boundary stiffness does not resist rigid motion), Phi_r^T M_bb Phi_r is a
rigid mass (mass, centre of gravity, inertia), and the modal effective masses
(M_qb Phi_r)^T (M_qb Phi_r) with the residual Phi_r^T m_B Phi_r make up that rigid mass (the
residual positive semi-definite: the modes do not carry more than the unit's mass).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import InputError, ShapeError
from ..model import EquipmentUnit

DIRECTIONS = ("x", "y", "z", "rx", "ry", "rz")
#: a K_bb below this times omega_q,min^2 max|M_bb| is rounding (a statically determinate boundary)
ZERO_STIFFNESS = 1e-6
#: relative tolerance of the Craig-Bampton structure checks (K_bq = 0, M_qq = I, K_qq diagonal);
#: OP4 files are often single precision (7 digits)
STRUCTURE_TOLERANCE = 1e-5
#: negative eigenvalues of M_bb - M_bq M_qb or K_bb down to this times the largest are rounding
#: (single-precision OP4 files give about 1e-8); they are clipped to zero in the unit
PSD_ROUNDING = 1e-6
#: K_bb Phi_r above this (relative, RigidBodyCheck.stiffness_residual) is not rounding
RIGID_TOLERANCE = 1e-5


def _matrix(name, value, shape=None):
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: does not read as a real matrix") from None
    if shape is not None and a.shape != shape:
        raise ShapeError(f"{name}: shape {a.shape}; expected {shape}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{name}: holds non-finite values; expected finite numbers")
    return a


def _sym_check(name, a):
    scale = max(float(np.max(np.abs(a))), 1e-300)
    asym = float(np.max(np.abs(a - a.T))) / scale
    if asym > STRUCTURE_TOLERANCE:
        raise InputError(f"{name}: not symmetric (max relative asymmetry {asym:.3g}); expected a symmetric matrix")
    return 0.5 * (a + a.T)


def clip_psd(a) -> np.ndarray:
    """The symmetric part of ``a`` with its negative (rounding) eigenvalues set to zero."""
    ev, vec = np.linalg.eigh(0.5 * (a + a.T))
    return (vec * np.maximum(ev, 0.0)) @ vec.T


def skew(v) -> np.ndarray:
    """Cross-product matrix: skew(a) @ b = a x b."""
    x, y, z = v
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rigid_body_modes(positions_m, frames=None, reference_point_m=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Rigid-body modes of P points with six DOFs each, (6P, 6) [-, m].

    Columns: unit translations x, y, z and rotations rx, ry, rz of the basic frame about
    ``reference_point_m``; rows: the DOFs x, y, z, rx, ry, rz of each point in its own output
    frame. ``frames`` (P, 3, 3): each point's frame, rows the frame's unit axes in basic (a
    Nastran coordinate system's transformation; ``None``: basic). A rotation theta moves a point
    at offset a by theta x a = -skew(a) theta.
    """
    x = np.asarray(positions_m, dtype=float).reshape(-1, 3)
    p = x.shape[0]
    beta = np.broadcast_to(np.eye(3), (p, 3, 3)) if frames is None else np.asarray(frames, dtype=float)
    if beta.shape != (p, 3, 3):
        raise ShapeError(f"rigid_body_modes: frames of shape {beta.shape}; expected ({p}, 3, 3)")
    r0 = np.asarray(reference_point_m, dtype=float)
    phi = np.zeros((6 * p, 6))
    for i in range(p):
        b = beta[i]
        phi[6 * i:6 * i + 3, :3] = b
        phi[6 * i:6 * i + 3, 3:] = -b @ skew(x[i] - r0)
        phi[6 * i + 3:6 * i + 6, 3:] = b
    return phi


@dataclass(frozen=True)
class RigidBodyCheck:
    """What :meth:`CraigBamptonModel.rigid_body_check` found (SI units of the model).

    Attributes
    ----------
    stiffness_residual : float
        max |K_bb Phi_r| / (max |K_bb| max |Phi_r|) [-] (rounding for a valid delivery).
    rigid_mass : (6, 6)
        Phi_r^T M_bb Phi_r about the reference point [kg, kg m, kg m^2].
    mass_kg : float
        Its translational mass (the mean of the three diagonal terms).
    translation_isotropy : float
        max |M_tt - m I| / m [-] of the translational block (0 for a consistent mass).
    cg_m : (3,)
        Centre of gravity relative to the reference point [m].
    inertia_cg : (3, 3)
        Inertia tensor about the centre of gravity [kg m^2].
    effective_mass : (n_q, 6)
        Modal effective masses (M_qb Phi_r)^2 per mode and direction [kg, kg m^2].
    effective_fraction : (6,)
        sum of the effective masses / rigid mass, per direction [-].
    residual : (6, 6)
        Phi_r^T m_B Phi_r, the residual mass (rigid mass minus the effective-mass matrices).
    residual_min_eigenvalue : float
        Its smallest eigenvalue relative to the largest (>= -rounding: valid).
    """

    stiffness_residual: float
    rigid_mass: np.ndarray
    mass_kg: float
    translation_isotropy: float
    cg_m: np.ndarray
    inertia_cg: np.ndarray
    effective_mass: np.ndarray
    effective_fraction: np.ndarray
    residual: np.ndarray
    residual_min_eigenvalue: float


@dataclass(frozen=True)
class CraigBamptonModel:
    """A Craig-Bampton reduced model (module docstring).

    Parameters
    ----------
    boundary_dofs : sequence of str
        Names of the b boundary DOFs (e.g. ``"20110010.z"``).
    boundary_mass : (b, b) [kg, kg m, kg m^2]
        M_bb.
    coupling_mass : (b, n_q) [kg^1/2, kg^1/2 m]
        M_bq (its transpose M_qb holds the modal participation factors).
    modal_frequency_hz : (n_q,) [Hz]
        Fixed-interface natural frequencies (K_qq = diag(omega_q^2)).
    boundary_stiffness : (b, b), optional [N/m, N, N m/rad]
        K_bb (``None`` or zeros for a statically determinate boundary).
    source : str
    notes : tuple of str
        What the reader did (dropped empty DOFs, rescaled modes).
    """

    boundary_dofs: tuple[str, ...]
    boundary_mass: np.ndarray
    coupling_mass: np.ndarray
    modal_frequency_hz: np.ndarray
    boundary_stiffness: np.ndarray | None = None
    source: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        s = object.__setattr__
        where = f"Craig-Bampton model {self.source}".rstrip()
        dofs = tuple(str(d) for d in self.boundary_dofs)
        b = len(dofs)
        if b == 0 or len(set(dofs)) != b:
            raise InputError(f"{where}.boundary_dofs: {list(dofs)}; expected distinct boundary DOF names")
        mbb = _sym_check(f"{where}.boundary_mass", _matrix(f"{where}.boundary_mass", self.boundary_mass, (b, b)))
        fq = np.atleast_1d(_matrix(f"{where}.modal_frequency_hz", self.modal_frequency_hz))
        if fq.ndim != 1 or np.any(fq <= 0):
            raise InputError(f"{where}.modal_frequency_hz: expected fixed-interface frequencies > 0 Hz, got "
                             f"{fq[:5].tolist()}...")
        mbq = _matrix(f"{where}.coupling_mass", self.coupling_mass, (b, fq.size))
        kbb = None
        if self.boundary_stiffness is not None:
            kbb = _sym_check(f"{where}.boundary_stiffness",
                             _matrix(f"{where}.boundary_stiffness", self.boundary_stiffness, (b, b)))
        # the reduced mass matrix must be positive semi-definite: its Schur complement on the boundary
        # M_bb - M_bq M_qb (the residual mass m_B) is, else the modes carry more mass than the unit
        res = mbb - mbq @ mbq.T
        ev = np.linalg.eigvalsh(res)
        if ev.min() < -PSD_ROUNDING * max(float(np.max(np.abs(mbb))), 1e-300):
            raise InputError(f"{where}: the residual mass M_bb - M_bq M_qb is not positive semi-definite (smallest "
                             f"eigenvalue {ev.min():.6g}, largest {ev.max():.6g}); the modal participations exceed "
                             "the boundary mass (check that the modes are mass-normalized)")
        if kbb is not None:
            evk = np.linalg.eigvalsh(kbb)
            if evk.min() < -PSD_ROUNDING * max(float(evk.max()), 1e-300):
                raise InputError(f"{where}.boundary_stiffness: not positive semi-definite (smallest eigenvalue "
                                 f"{evk.min():.6g}, largest {evk.max():.6g}); expected the Guyan stiffness of the "
                                 "boundary")
        for a in (mbb, mbq, fq) + (() if kbb is None else (kbb,)):
            a.setflags(write=False)
        s(self, "boundary_dofs", dofs)
        s(self, "boundary_mass", mbb)
        s(self, "coupling_mass", mbq)
        s(self, "modal_frequency_hz", fq)
        s(self, "boundary_stiffness", kbb)
        s(self, "notes", tuple(self.notes))

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_matrices(cls, stiffness, mass, n_boundary: int, boundary_dofs: Sequence[str] | None = None, *,
                      drop_empty: bool = True, source: str = "") -> "CraigBamptonModel":
        """From the full reduced K and M (boundary DOFs first, then the modal coordinates).

        Checks the Craig-Bampton structure (K_bq = 0, M_qq = I or diagonal, K_qq diagonal) to
        ``STRUCTURE_TOLERANCE``; rescales modes whose modal mass is not 1 (with a note). Boundary
        DOFs with neither stiffness nor mass (rows of K and M all zero, e.g. the rotations of a
        grid on solid elements) cannot carry a unit's load: dropped with a note when
        ``drop_empty``, else refused.
        """
        where = f"Craig-Bampton model {source}".rstrip()
        k = _matrix(f"{where} stiffness", stiffness)
        m = _matrix(f"{where} mass", mass)
        if k.ndim != 2 or k.shape[0] != k.shape[1] or m.shape != k.shape:
            raise ShapeError(f"{where}: stiffness {k.shape} and mass {m.shape}; expected square matrices of one size")
        n = k.shape[0]
        nb = int(n_boundary)
        if not 0 < nb < n:
            raise InputError(f"{where}: n_boundary = {n_boundary!r}; expected 0 < n_boundary < {n} (the matrix size)")
        dofs = tuple(f"b{i + 1}" for i in range(nb)) if boundary_dofs is None else tuple(boundary_dofs)
        if len(dofs) != nb:
            raise ShapeError(f"{where}: {len(dofs)} boundary DOF names for {nb} boundary DOFs")
        notes = []
        kq, mq = k[nb:, nb:], m[nb:, nb:]
        kscale = max(float(np.max(np.abs(np.diag(kq)))), 1e-300)
        kbq = float(np.max(np.abs(k[:nb, nb:]))) if nb < n else 0.0
        if kbq > STRUCTURE_TOLERANCE * kscale:
            raise InputError(f"{where}: the boundary-modal stiffness block K_bq is not zero (max {kbq:.4g} against "
                             f"max K_qq {kscale:.4g}); expected a Craig-Bampton K (check n_boundary = {nb})")
        off = kq - np.diag(np.diag(kq))
        if np.max(np.abs(off)) > STRUCTURE_TOLERANCE * kscale:
            raise InputError(f"{where}: the modal stiffness K_qq is not diagonal (max off-diagonal "
                             f"{np.max(np.abs(off)):.4g}); expected diag(omega_q^2) (check n_boundary = {nb})")
        mqd = np.diag(mq)
        if np.any(mqd <= 0) or np.max(np.abs(mq - np.diag(mqd))) > STRUCTURE_TOLERANCE * max(float(mqd.max()), 1e-300):
            raise InputError(f"{where}: the modal mass M_qq is not a positive diagonal matrix; expected the identity "
                             f"(mass-normalized fixed-interface modes; check n_boundary = {nb})")
        lam = np.diag(kq) / mqd
        if np.any(lam <= 0):
            i = int(np.argmax(lam <= 0))
            raise InputError(f"{where}: modal coordinate {i + 1} has K_qq / M_qq = {lam[i]:.4g}; expected "
                             "omega_q^2 > 0")
        scale = 1.0 / np.sqrt(mqd)
        if np.max(np.abs(mqd - 1.0)) > STRUCTURE_TOLERANCE:
            notes.append(f"modal coordinates rescaled to unit modal mass (M_qq from {mqd.min():.4g} to "
                         f"{mqd.max():.4g})")
        kbb, mbb, mbq = k[:nb, :nb], m[:nb, :nb], m[:nb, nb:] * scale[None, :]
        empty = np.flatnonzero((np.max(np.abs(k[:nb]), axis=1) == 0) & (np.max(np.abs(m[:nb]), axis=1) == 0))
        if empty.size:
            names = [dofs[i] for i in empty]
            if not drop_empty:
                raise InputError(f"{where}: boundary DOFs {names} have neither stiffness nor mass; expected every "
                                 "boundary DOF to carry some (or drop them)")
            keep = np.setdiff1d(np.arange(nb), empty)
            notes.append(f"dropped {empty.size} boundary DOFs with neither stiffness nor mass: {', '.join(names)}")
            kbb, mbb, mbq = kbb[np.ix_(keep, keep)], mbb[np.ix_(keep, keep)], mbq[keep]
            dofs = tuple(dofs[i] for i in keep)
        order = np.argsort(lam, kind="stable")
        return cls(dofs, mbb, mbq[:, order], np.sqrt(lam[order]) / (2 * np.pi), kbb, source, tuple(notes))

    # ------------------------------------------------------------------ quantities
    @property
    def n_boundary(self) -> int:
        return len(self.boundary_dofs)

    @property
    def n_modes(self) -> int:
        return self.modal_frequency_hz.size

    @property
    def participation(self) -> np.ndarray:
        """L = M_qb, (n_q, b)."""
        return self.coupling_mass.T

    @property
    def residual_mass(self) -> np.ndarray:
        """m_B = M_bb - M_bq M_qb, (b, b)."""
        return self.boundary_mass - self.coupling_mass @ self.coupling_mass.T

    def stiffness_is_zero(self) -> bool:
        """K_bb is rounding: below ``ZERO_STIFFNESS`` omega_q,min^2 max|M_bb| (or absent)."""
        if self.boundary_stiffness is None:
            return True
        w2 = (2 * np.pi * float(self.modal_frequency_hz.min())) ** 2
        return float(np.max(np.abs(self.boundary_stiffness))) <= ZERO_STIFFNESS * w2 * float(
            np.max(np.abs(self.boundary_mass)))

    def apparent_mass_matrix(self, omega, damping_ratio) -> np.ndarray:
        """M~(omega) by the Craig-Bampton formula of the module docstring, (F, b, b) complex."""
        w = np.asarray(omega, dtype=float)[:, None]
        wq = 2 * np.pi * self.modal_frequency_hz[None, :]
        xi = np.broadcast_to(np.asarray(damping_ratio, dtype=float), self.modal_frequency_hz.shape)[None, :]
        g = w**2 / (wq**2 - w**2 + 2j * xi * wq * w)  # (F, n_q)
        out = self.boundary_mass[None] + np.einsum("bq,fq,cq->fbc", self.coupling_mass, g, self.coupling_mass)
        if self.boundary_stiffness is not None:
            out = out - self.boundary_stiffness[None] / (w[:, :, None] ** 2)
        return out

    # ------------------------------------------------------------------ checks
    def rigid_body_check(self, phi_r) -> RigidBodyCheck:
        """Checks against the boundary's rigid-body modes ``phi_r`` (b, 6) (module docstring)."""
        phi = _matrix("rigid_body_check phi_r", phi_r, (self.n_boundary, 6))
        kbb = np.zeros((self.n_boundary,) * 2) if self.boundary_stiffness is None else self.boundary_stiffness
        ks = max(float(np.max(np.abs(kbb))), 1e-300) * float(np.max(np.abs(phi)))
        kres = float(np.max(np.abs(kbb @ phi))) / ks if np.any(kbb) else 0.0
        mr = phi.T @ self.boundary_mass @ phi
        mr = 0.5 * (mr + mr.T)
        m = float(np.trace(mr[:3, :3]) / 3)
        iso = float(np.max(np.abs(mr[:3, :3] - m * np.eye(3)))) / m if m > 0 else float("inf")
        # about the reference point: M_tr = -m skew(c)  =>  c from its off-diagonal terms
        mtr = mr[:3, 3:]
        c = np.array([mtr[1, 2] - mtr[2, 1], mtr[2, 0] - mtr[0, 2], mtr[0, 1] - mtr[1, 0]]) / (2 * m)
        sc = skew(c)
        j_cg = mr[3:, 3:] - m * (sc.T @ sc)
        lq = self.participation @ phi  # (n_q, 6)
        meff = lq**2
        diag = np.diag(mr)
        frac = np.where(diag > 0, meff.sum(axis=0) / np.where(diag > 0, diag, 1.0), np.nan)
        resid = phi.T @ self.residual_mass @ phi
        ev = np.linalg.eigvalsh(0.5 * (resid + resid.T))
        return RigidBodyCheck(kres, mr, m, iso, c, j_cg, meff, frac, resid, float(ev.min() / max(ev.max(), 1e-300)))

    def project_rigid_body_modes(self, phi_r) -> "CraigBamptonModel":
        """The model with K_bb replaced by P K_bb P, P = I - Phi_r Phi_r^+ (the orthogonal projector off
        the rigid motions ``phi_r`` (b, 6)), so that K_bb Phi_r = 0 exactly. A single-precision
        delivery leaves K_bb Phi_r at its rounding (1e-8 of K), which the -K_bb / omega^2 term of
        the apparent mass turns into a spurious mass growing as 1 / omega^2 (0.2 % of the rigid
        mass at 1 Hz for tests/data/nastran/cb_se_n11); the projection removes it and changes K_bb
        by that rounding only (the note states by how much). Refused when K_bb Phi_r is not
        rounding (:data:`RIGID_TOLERANCE`): the frames or the geometry are wrong."""
        phi = _matrix("project_rigid_body_modes phi_r", phi_r, (self.n_boundary, 6))
        if self.boundary_stiffness is None:
            return self
        chk = self.rigid_body_check(phi)
        if chk.stiffness_residual > RIGID_TOLERANCE:
            raise InputError(f"Craig-Bampton model {self.source}: K_bb does not annihilate the rigid-body motions of "
                             f"the boundary (max |K_bb Phi_r| = {chk.stiffness_residual:.3g} of max |K_bb| "
                             "max |Phi_r|, "
                             f"expected rounding below {RIGID_TOLERANCE:g}); the boundary frames or positions do not "
                             "belong to the matrices (for a Nastran punch file, try blank_cd = 'cp'), or the model is "
                             "not free at its boundary")
        p = np.eye(self.n_boundary) - phi @ np.linalg.pinv(phi)
        k = p @ self.boundary_stiffness @ p
        k = 0.5 * (k + k.T)
        change = float(np.max(np.abs(k - self.boundary_stiffness)) / np.max(np.abs(self.boundary_stiffness)))
        from dataclasses import replace

        note = (f"K_bb projected off the rigid-body motions (K_bb Phi_r was {chk.stiffness_residual:.2g}; K_bb "
                f"changed by {change:.2g} of its largest entry)")
        return replace(self, boundary_stiffness=k, notes=(*self.notes, note))

    # ------------------------------------------------------------------ units
    def to_unit(self, name: str, interface_dofs: Sequence[str] | None = None, *, damping_ratio=0.02,
                total_mass_kg: float | None = None, keep_stiffness: bool | None = None) -> EquipmentUnit:
        """The unit on the boundary DOFs (``interface_dofs``: the carrier labels, in boundary order;
        default the boundary DOF names): L = M_qb, m_B = M_bb - M_bq M_qb, and K_bb as the
        boundary stiffness unless it is rounding (:meth:`stiffness_is_zero`, a single-point
        boundary: then the plain effective-mass unit). ``keep_stiffness`` forces either way."""
        dofs = self.boundary_dofs if interface_dofs is None else tuple(interface_dofs)
        if len(dofs) != self.n_boundary:
            raise InputError(f"unit {name!r}: {len(dofs)} interface DOFs for {self.n_boundary} boundary DOFs "
                             f"{list(self.boundary_dofs)}; expected one carrier DOF per boundary DOF")
        keep = (not self.stiffness_is_zero()) if keep_stiffness is None else bool(keep_stiffness)
        if keep and self.boundary_stiffness is None:
            keep = False
        if not keep and len(dofs) > 6:
            raise InputError(f"unit {name!r}: {len(dofs)} boundary DOFs and a zero boundary stiffness; a unit on more "
                             "than 6 DOFs is a Craig-Bampton unit on several points and keeps K_bb")
        xi = np.broadcast_to(np.asarray(damping_ratio, dtype=float), self.modal_frequency_hz.shape)
        # negative eigenvalues here are rounding (checked in __post_init__)
        return EquipmentUnit(name=name, interface_dofs=dofs, natural_frequency_hz=self.modal_frequency_hz,
                             damping_ratio=np.array(xi), participation=self.participation,
                             residual_mass=clip_psd(self.residual_mass), total_mass_kg=total_mass_kg,
                             boundary_stiffness=clip_psd(self.boundary_stiffness) if keep else None)

    def to_rigid_unit(self, name: str, phi_r, interface_dofs: Sequence[str], reference_dofs: Sequence[str], *,
                      damping_ratio=0.02, total_mass_kg: float | None = None) -> EquipmentUnit:
        """The unit with a rigid base: its boundary moves as ``phi_r`` (b, 6) times the six
        reference-point DOFs (an :class:`EquipmentUnit` with ``attachment = phi_r``, on the 6-DOF
        effective-mass form L = M_qb Phi_r, m_B = Phi_r^T (M_bb - M_bq M_qb) Phi_r). Exact for a
        single-point boundary; for several points it neglects the boundary's flexibility
        (K_bb Phi_r = 0, so K_bb drops out)."""
        phi = _matrix("to_rigid_unit phi_r", phi_r, (self.n_boundary, 6))
        xi = np.broadcast_to(np.asarray(damping_ratio, dtype=float), self.modal_frequency_hz.shape)
        mb = clip_psd(phi.T @ self.residual_mass @ phi)
        return EquipmentUnit(name=name, interface_dofs=tuple(interface_dofs),
                             natural_frequency_hz=self.modal_frequency_hz, damping_ratio=np.array(xi),
                             participation=self.participation @ phi, residual_mass=mb, total_mass_kg=total_mass_kg,
                             attachment=phi, reference_dofs=tuple(reference_dofs))


def craig_bampton_reduce(stiffness, mass, boundary: Sequence[int], *, n_modes: int | None = None,
                         boundary_dofs: Sequence[str] | None = None, source: str = "") -> CraigBamptonModel:
    """Craig-Bampton reduction of a unit's FE matrices (K, M) onto the DOF indices ``boundary``:
    the constraint modes Psi = -K_ii^-1 K_ib and the first ``n_modes`` (default all)
    fixed-interface modes of (K_ii, M_ii), mass-normalized. With every mode kept the reduction is
    exact (a change of coordinates)."""
    import scipy.linalg as sla

    k = np.asarray(stiffness, dtype=float)
    m = np.asarray(mass, dtype=float)
    b = np.asarray(boundary, dtype=int)
    i = np.setdiff1d(np.arange(k.shape[0]), b)
    kii, kib = k[np.ix_(i, i)], k[np.ix_(i, b)]
    psi = -np.linalg.solve(kii, kib)
    lam, phi = sla.eigh(kii, m[np.ix_(i, i)])
    if n_modes is not None:
        lam, phi = lam[:n_modes], phi[:, :n_modes]
    tb = np.zeros((k.shape[0], b.size))
    tb[b, np.arange(b.size)] = 1.0
    tb[i] = psi
    tq = np.zeros((k.shape[0], lam.size))
    tq[i] = phi
    kbb = tb.T @ k @ tb
    mbb = tb.T @ m @ tb
    mbq = tb.T @ m @ tq
    return CraigBamptonModel(tuple(f"b{j + 1}" for j in range(b.size)) if boundary_dofs is None
                             else tuple(boundary_dofs), 0.5 * (mbb + mbb.T), mbq, np.sqrt(lam) / (2 * np.pi),
                             0.5 * (kbb + kbb.T), source)
