"""Model data: carrier, equipment units, excitation, coupled system.

Frozen dataclasses, validated when built. Array fields may carry leading batch
(sample) axes, e.g. ``natural_frequency_hz`` of shape ``(n_samples, n_modes)``;
the trailing axes are what the docstrings state. A perturbed model is a new
object built with :func:`dataclasses.replace`, never a mutated one.

Nomenclature (paper symbol -> code name), see ``docs/nomenclature.md``:

=================  ===============================  ===================
paper              code                             unit
=================  ===============================  ===================
omega_n / 2 pi     ``natural_frequency_hz``         Hz
xi_n               ``damping`` (viscous)            -
zeta_n             ``damping`` (hysteretic)         -
Phi_f              ``mode_shapes``                  kg^-1/2
Phi_r              ``rigid_shapes``                 -
L_nr               ``participation`` (carrier)      kg^1/2
G_I/F              ``static_compliance``            m/N
phi(y_ex)          ``force_shapes``                 kg^-1/2
L_n                ``participation`` (unit)         kg^1/2
m_B                ``residual_mass``                kg
=================  ===============================  ===================
"""

from __future__ import annotations

from dataclasses import dataclass, field
from dataclasses import field as _dc_field
from typing import Any, Sequence

import numpy as np

from .errors import InputError, ShapeError

DAMPING_MODELS = ("viscous", "hysteretic")
#: a residual compliance at or below this times the size of G is rounding noise (treated as zero)
RESIDUAL_ROUNDING = 1e3 * np.finfo(float).eps


# --------------------------------------------------------------------------- checks
def _array(name: str, value: Any, *, ndim_min: int, dtype=float) -> np.ndarray:
    try:
        arr = np.array(value, dtype=dtype)
    except (TypeError, ValueError) as exc:
        raise InputError(f"{name}: could not read {value!r} as numbers ({exc})") from None
    if arr.ndim < ndim_min:
        raise ShapeError(f"{name}: expected at least {ndim_min} dimension(s), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise InputError(
            f"{name}: value {float(arr[tuple(bad)])!r} at index {tuple(int(i) for i in bad)} is not finite; "
            "expected finite numbers"
        )
    arr.setflags(write=False)
    return arr


def _positive(name: str, arr: np.ndarray, *, allow_zero: bool = False) -> None:
    bad = arr < 0 if allow_zero else arr <= 0
    if np.any(bad):
        idx = tuple(int(i) for i in np.argwhere(bad)[0])
        want = ">= 0" if allow_zero else "> 0"
        raise InputError(f"{name}: value {float(arr[idx])!r} at index {idx}; expected {want}")


def _labels(name: str, labels: Sequence[str] | None, n: int, default_prefix: str) -> tuple[str, ...]:
    if labels is None:
        return tuple(f"{default_prefix}{i + 1}" for i in range(n))
    labels = tuple(str(s) for s in labels)
    if len(labels) != n:
        raise ShapeError(f"{name}: {len(labels)} labels given for {n} entries")
    if len(set(labels)) != len(labels):
        dup = sorted({s for s in labels if labels.count(s) > 1})
        raise InputError(f"{name}: duplicate labels {dup}; expected unique names")
    return labels


def _check_symmetric_psd(name: str, mat: np.ndarray, *, definite: bool, reference=None) -> None:
    """Symmetric (to 1e-8 relative) and positive (semi-)definite, over batch axes.

    ``reference`` is the matrix whose size sets both tolerances (e.g. the full static
    compliance G when checking G_res, which is pure rounding noise for a complete modal base:
    measured against the noise itself, the noise is "asymmetric" and "indefinite").
    """
    ref = mat if reference is None else reference
    scale = np.max(np.abs(ref), axis=(-2, -1), keepdims=True)
    scale = np.where(scale > 0, scale, 1.0)
    asym = np.max(np.abs(mat - np.swapaxes(mat, -1, -2)) / scale)
    if asym > 1e-8:
        raise InputError(f"{name}: not symmetric (max relative asymmetry {asym:.3g}); expected a symmetric matrix")
    eig = np.linalg.eigvalsh(0.5 * (mat + np.swapaxes(mat, -1, -2)))
    emin = eig.min()
    tol = 1e-10 * (np.max(np.abs(eig)) if reference is None else np.max(np.abs(reference)))
    if definite and emin <= 0:
        raise InputError(
            f"{name}: not positive definite (smallest eigenvalue {emin:.6g}); expected a symmetric positive "
            "definite matrix"
        )
    if not definite and emin < -tol:
        raise InputError(
            f"{name}: not positive semi-definite (smallest eigenvalue {emin:.6g}); expected a symmetric "
            "positive semi-definite matrix"
        )


#: labels whose last dot-separated part is one of these are rotation DOFs (e.g. ``"MEPED.rx"``)
ROTATION_SUFFIXES = ("rx", "ry", "rz")
DOF_KINDS = ("translation", "rotation")


def dof_kind_of_label(label: str) -> str:
    """``"rotation"`` for a label ending in ``.rx``, ``.ry`` or ``.rz`` (or equal to one), else
    ``"translation"``: the default of :attr:`Carrier.interface_dof_kinds`."""
    return "rotation" if str(label).rsplit(".", 1)[-1].lower() in ROTATION_SUFFIXES else "translation"


# --------------------------------------------------------------------------- surface data
@dataclass(frozen=True)
class CarrierSurface:
    """Surface grid of a carrier for distributed pressure loads (the acoustic source, Eq. 22).

    Independent of the interface DOFs: the interface DOFs (``Carrier.dof_labels``, any of the six
    DOFs of any node) are where units attach; the surface is where pressure acts. Each grid
    point stands for a patch of the surface (an element face's share), so surface integrals are
    sums ``sum_i f(x_i) area_i``.

    Parameters
    ----------
    points_m : (P, 3) [m]
        Grid points (2-D input gets z = 0).
    area_m2 : (P,) [m^2]
        Area each point stands for (sum = the wetted area of one face).
    normals : (P, 3) [-]
        Unit outward normal at each point (normalized on input).
    mode_shapes : (n_modes, P) [kg^-1/2]
        Normal component phi_m(x_i) . n_i of the mass-normalized flexural mode shapes (the same
        modes and order as the carrier's ``mode_shapes``).
    source : str
        Provenance ("plate closed form", "CalculiX S8R faces", ...).
    """

    points_m: np.ndarray
    area_m2: np.ndarray
    normals: np.ndarray
    mode_shapes: np.ndarray
    source: str = ""

    def __post_init__(self):
        s = object.__setattr__
        x = _array("carrier.surface.points_m", self.points_m, ndim_min=2)
        if x.ndim != 2 or x.shape[1] not in (2, 3):
            raise ShapeError(f"carrier.surface.points_m: shape {x.shape}; expected (n_points, 3)")
        if x.shape[1] == 2:
            x = np.column_stack([x, np.zeros(len(x))])
            x.setflags(write=False)
        P = x.shape[0]
        a = _array("carrier.surface.area_m2", self.area_m2, ndim_min=1)
        if a.shape != (P,):
            raise ShapeError(f"carrier.surface.area_m2: shape {a.shape}; expected ({P},)")
        _positive("carrier.surface.area_m2", a, allow_zero=True)
        nrm = _array("carrier.surface.normals", self.normals, ndim_min=1)
        if nrm.ndim == 1:
            nrm = np.broadcast_to(nrm, (P, nrm.shape[0]))
        if nrm.shape != (P, 3):
            raise ShapeError(f"carrier.surface.normals: shape {nrm.shape}; expected ({P}, 3)")
        ln = np.linalg.norm(nrm, axis=1)
        if np.any(ln <= 0):
            raise InputError("carrier.surface.normals: a zero vector; expected unit normals")
        nrm = nrm / ln[:, None]
        nrm.setflags(write=False)
        phi = _array("carrier.surface.mode_shapes", self.mode_shapes, ndim_min=2)
        if phi.ndim != 2 or phi.shape[1] != P:
            raise ShapeError(f"carrier.surface.mode_shapes: shape {phi.shape}; expected (n_modes, {P})")
        s(self, "points_m", x)
        s(self, "area_m2", a)
        s(self, "normals", nrm)
        s(self, "mode_shapes", phi)
        s(self, "source", str(self.source))

    @property
    def n_points(self) -> int:
        return self.points_m.shape[0]

    @property
    def n_modes(self) -> int:
        return self.mode_shapes.shape[0]

    @property
    def total_area_m2(self) -> float:
        return float(np.sum(self.area_m2))

    @property
    def mean_normal(self) -> np.ndarray:
        """Area-weighted mean unit normal (the reference of a plane wave's incidence)."""
        v = np.sum(self.normals * self.area_m2[:, None], axis=0)
        nv = np.linalg.norm(v)
        return v / nv if nv > 0 else np.array([0.0, 0.0, 1.0])

    def select_modes(self, keep) -> "CarrierSurface":
        from dataclasses import replace

        return replace(self, mode_shapes=self.mode_shapes[np.asarray(keep)])


# --------------------------------------------------------------------------- carrier
@dataclass(frozen=True)
class Carrier:
    """Carrier structure (e.g. a panel) described by its modal mobility (paper Sec. III.B).

    Parameters
    ----------
    natural_frequency_hz : array (..., n_modes) [Hz]
        Flexural natural frequencies (Eq. 13), fixed at the base, free at the interfaces.
    damping : array (..., n_modes) [-]
        Viscous damping ratio xi_n or hysteretic loss factor zeta_n per mode (Eq. 13 and the
        remark after it), according to ``damping_model``.
    mode_shapes : array (..., n_modes, n_dof) [kg^-1/2]
        Mass-normalized flexural mode shapes Phi_f at the interface DOFs (Eq. 8).
    participation : array (..., n_modes, n_dir) [kg^1/2]
        Modal participation factors L_nr of the flexural modes for the base directions (Eq. 21).
    rigid_shapes : array (n_dir, n_dof) [-]
        Rigid-body mode shapes Phi_r at the interface DOFs: the interface motion per unit
        base motion along each base direction (Eq. 7).
    mass_kg : float [kg]
        Carrier mass (information and diagnostics; effective masses must not exceed it).
    damping_model : {"viscous", "hysteretic"}
    static_compliance : array (..., n_dof, n_dof) [m/N or rad/(N m)], optional
        Static compliance G_I/F between the interface DOFs with the base fixed (Eq. 20).
    force_shapes : array (..., n_modes, n_force) [kg^-1/2], optional
        Mode-shape values at external-force points phi(y_ex) (Eq. 22).
    dof_labels, direction_labels, force_labels : sequences of str, optional
        Names of the interface DOFs (e.g. ``"MEPED.z"``), base directions (``"z"``) and
        force points.
    residual : array (..., n_dof, n_dof) [m/N], optional
        The residual compliance G_res of the truncated modes given directly (instead of computing
        it from ``static_compliance`` by Eq. 20). Uncertainty studies use it so that scatter on
        the retained modes does not leak into the truncated modes' compliance. When
        ``static_compliance`` is given too, the residual's symmetry and definiteness are judged
        relative to the size of G (a complete modal base leaves a residual of rounding noise).
    stiffness_damping_beta_s : float [s], optional
        Stiffness-proportional (Rayleigh) damping coefficient beta of a viscous carrier,
        C = alpha M + beta K, i.e. 2 xi_n omega_n = alpha + beta omega_n^2. Only the damped
        residual uses it (the truncated modes' quasi-static compliance G_res / (1 + j omega beta),
        see :class:`CoupledSystem`); the retained modes' damping stays in ``damping``. Not
        allowed for a hysteretic carrier.
    dof_kinds : sequence of {"translation", "rotation"}, optional
        Kind of each interface DOF: sets the units of the output channels (translation: g, N;
        rotation: rad/s^2, N m). Default (``None``): from the labels, ``"rotation"`` for labels
        ending in ``.rx``, ``.ry`` or ``.rz`` (:func:`dof_kind_of_label`), else
        ``"translation"``; :attr:`interface_dof_kinds` gives the kinds in use.
    surface : CarrierSurface, optional
        The carrier's wetted surface for distributed (acoustic) loads: grid points with the area
        and normal each stands for, and the flexural mode shapes' normal component there
        (``docs/acoustic.md``). Unbatched: sampled parameters do not change it.
    """

    natural_frequency_hz: np.ndarray
    damping: np.ndarray
    mode_shapes: np.ndarray
    participation: np.ndarray
    rigid_shapes: np.ndarray
    mass_kg: float
    damping_model: str = "viscous"
    static_compliance: np.ndarray | None = None
    force_shapes: np.ndarray | None = None
    dof_labels: tuple[str, ...] | None = None
    direction_labels: tuple[str, ...] | None = None
    force_labels: tuple[str, ...] | None = None
    residual: np.ndarray | None = None
    stiffness_damping_beta_s: float | None = None
    dof_kinds: tuple[str, ...] | None = None
    surface: "CarrierSurface | None" = None

    def __post_init__(self):
        s = object.__setattr__
        fn = _array("carrier.natural_frequency_hz", self.natural_frequency_hz, ndim_min=1)
        _positive("carrier.natural_frequency_hz", fn)
        n = fn.shape[-1]
        eta = _array("carrier.damping", self.damping, ndim_min=0)
        eta = np.broadcast_to(eta, np.broadcast_shapes(eta.shape, fn.shape[-1:]))
        _positive("carrier.damping", eta, allow_zero=True)
        if self.damping_model not in DAMPING_MODELS:
            raise InputError(
                f"carrier.damping_model: {self.damping_model!r}; expected one of {DAMPING_MODELS}"
            )
        phi = _array("carrier.mode_shapes", self.mode_shapes, ndim_min=2)
        if phi.shape[-2] != n:
            raise ShapeError(
                f"carrier.mode_shapes: shape {phi.shape} has {phi.shape[-2]} modes on axis -2; "
                f"natural_frequency_hz has {n} modes"
            )
        p = phi.shape[-1]
        lnr = _array("carrier.participation", self.participation, ndim_min=1)
        if lnr.ndim == 1:
            lnr = lnr[:, None]
        if lnr.shape[-2] != n:
            raise ShapeError(
                f"carrier.participation: shape {lnr.shape} has {lnr.shape[-2]} modes on axis -2; expected {n}"
            )
        r = lnr.shape[-1]
        phir = _array("carrier.rigid_shapes", self.rigid_shapes, ndim_min=1)
        if phir.ndim == 1:
            phir = phir[None, :]
        if phir.shape != (r, p):
            raise ShapeError(
                f"carrier.rigid_shapes: shape {phir.shape}; expected (n_dir, n_dof) = ({r}, {p}) from "
                "participation and mode_shapes"
            )
        m = float(self.mass_kg)
        if not np.isfinite(m) or m <= 0:
            raise InputError(f"carrier.mass_kg: {self.mass_kg!r}; expected a finite mass > 0 kg")
        s(self, "natural_frequency_hz", fn)
        s(self, "damping", eta)
        s(self, "mode_shapes", phi)
        s(self, "participation", lnr)
        s(self, "rigid_shapes", phir)
        s(self, "mass_kg", m)
        g = None
        if self.static_compliance is not None:
            g = _array("carrier.static_compliance", self.static_compliance, ndim_min=2)
            if g.shape[-2:] != (p, p):
                raise ShapeError(
                    f"carrier.static_compliance: shape {g.shape}; expected (..., {p}, {p}) for {p} interface DOFs"
                )
            _check_symmetric_psd("carrier.static_compliance", g, definite=True)
            s(self, "static_compliance", g)
        if self.residual is not None:
            gr = _array("carrier.residual", self.residual, ndim_min=2)
            if gr.shape[-2:] != (p, p):
                raise ShapeError(f"carrier.residual: shape {gr.shape}; expected (..., {p}, {p})")
            _check_symmetric_psd("carrier.residual", gr, definite=False, reference=g)
            s(self, "residual", gr)
        elif g is not None:
            # Eq. (20): the residual must be positive semi-definite, else the retained modes are
            # more compliant than the structure itself.
            try:
                _check_symmetric_psd("carrier residual compliance G_res (Eq. 20)", self.residual_compliance(),
                                     definite=False, reference=g)
            except InputError as exc:
                raise InputError(
                    f"{exc}. The static compliance of the retained modes exceeds carrier.static_compliance: "
                    "the modal data and G do not belong to the same structure (check units and normalization)"
                ) from None
        if self.stiffness_damping_beta_s is not None:
            beta = self.stiffness_damping_beta_s
            try:
                beta = float(beta)
            except (TypeError, ValueError):
                beta = float("nan")
            if not np.isfinite(beta) or beta < 0:
                raise InputError(f"carrier.stiffness_damping_beta_s: {self.stiffness_damping_beta_s!r}; expected a "
                                 "finite coefficient >= 0 s")
            if self.damping_model != "viscous":
                raise InputError(f"carrier.stiffness_damping_beta_s: {beta!r} s given for a {self.damping_model!r} "
                                 "carrier; expected damping_model 'viscous' (Rayleigh damping C = alpha M + beta K)")
            s(self, "stiffness_damping_beta_s", beta)
        if self.force_shapes is not None:
            fs = _array("carrier.force_shapes", self.force_shapes, ndim_min=1)
            if fs.ndim == 1:
                fs = fs[:, None]
            if fs.shape[-2] != n:
                raise ShapeError(f"carrier.force_shapes: shape {fs.shape}; expected (..., {n}, n_force)")
            s(self, "force_shapes", fs)
            nf = fs.shape[-1]
        else:
            nf = 0
        s(self, "dof_labels", _labels("carrier.dof_labels", self.dof_labels, p, "dof"))
        s(self, "direction_labels", _labels("carrier.direction_labels",
                                            ("z",) if self.direction_labels is None and r == 1
                                            else self.direction_labels, r, "dir"))
        s(self, "force_labels", _labels("carrier.force_labels", self.force_labels, nf, "force"))
        if self.dof_kinds is not None:
            kinds = tuple(str(k) for k in self.dof_kinds)
            if len(kinds) != p:
                raise ShapeError(f"carrier.dof_kinds: {len(kinds)} kinds given for {p} interface DOFs")
            bad = [k for k in kinds if k not in DOF_KINDS]
            if bad:
                raise InputError(f"carrier.dof_kinds: {bad[0]!r}; expected one of {DOF_KINDS}")
            s(self, "dof_kinds", kinds)
        if self.surface is not None:
            if not isinstance(self.surface, CarrierSurface):
                raise InputError(f"carrier.surface: {type(self.surface).__name__}; expected a CarrierSurface")
            if self.surface.n_modes != n:
                raise ShapeError(f"carrier.surface.mode_shapes: {self.surface.n_modes} modes; the carrier has {n}")
        # effective masses of a single sample must not exceed the carrier mass, along every
        # translational base direction (a rotational one, rx/ry/rz, is an inertia [kg m^2])
        meff = np.sum(lnr**2, axis=-2)
        labels = self.direction_labels or ()
        trans = np.array([not str(d).startswith("r") for d in labels] if len(labels) == meff.shape[-1]
                         else [True] * meff.shape[-1])
        if np.any(meff[..., trans] > 1.0001 * m):
            raise InputError(
                f"carrier.participation: total effective mass {float(np.max(meff[..., trans])):.6g} kg exceeds "
                f"carrier.mass_kg = {m:.6g} kg; expected sum(L_nr^2) <= mass"
            )

    @property
    def n_modes(self) -> int:
        return self.natural_frequency_hz.shape[-1]

    @property
    def n_dof(self) -> int:
        return self.mode_shapes.shape[-1]

    @property
    def interface_dof_kinds(self) -> tuple[str, ...]:
        """``"translation"`` or ``"rotation"`` per interface DOF: ``dof_kinds``, else from the labels."""
        if self.dof_kinds is not None:
            return self.dof_kinds
        return tuple(dof_kind_of_label(d) for d in self.dof_labels)

    @property
    def n_directions(self) -> int:
        return self.participation.shape[-1]

    @property
    def n_force_points(self) -> int:
        return 0 if self.force_shapes is None else self.force_shapes.shape[-1]

    @property
    def batch_shape(self) -> tuple[int, ...]:
        shapes = [self.natural_frequency_hz.shape[:-1], self.damping.shape[:-1],
                  self.mode_shapes.shape[:-2], self.participation.shape[:-2]]
        for g in (self.static_compliance, self.residual):
            if g is not None:
                shapes.append(g.shape[:-2])
        return np.broadcast_shapes(*shapes)

    @property
    def effective_mass_kg(self) -> np.ndarray:
        """Effective masses L_nr^2 per mode and base direction [kg], shape (..., n_modes, n_dir)."""
        return self.participation**2

    def residual_compliance(self) -> np.ndarray | None:
        """G_res of Eq. (20) [m/N], shape (..., n_dof, n_dof); ``None`` without static compliance.

        A residual below rounding (max |G_res| <= 1e3 eps max |G|, per sample: a complete modal
        base) is returned as exact zeros.
        """
        if self.residual is not None:
            return self.residual
        if self.static_compliance is None:
            return None
        from .physics.mobility import static_residual

        g_res = static_residual(self.static_compliance, self.mode_shapes, self.natural_frequency_hz)
        size = np.max(np.abs(self.static_compliance), axis=(-2, -1), keepdims=True)
        noise = np.max(np.abs(g_res), axis=(-2, -1), keepdims=True) <= RESIDUAL_ROUNDING * size
        return np.where(noise, 0.0, g_res) if np.any(noise) else g_res

    def dof_index(self, label: str) -> int:
        try:
            return self.dof_labels.index(label)
        except ValueError:
            raise InputError(
                f"interface DOF {label!r} is not a carrier DOF; carrier DOFs are {list(self.dof_labels)}"
            ) from None

    def truncated(self, max_frequency_hz: float) -> "Carrier":
        """The same carrier with only the modes at or below ``max_frequency_hz`` (unbatched carriers)."""
        if self.batch_shape:
            raise InputError("Carrier.truncated: only an unbatched carrier can be truncated")
        keep = self.natural_frequency_hz <= max_frequency_hz
        if not np.any(keep):
            raise InputError(f"Carrier.truncated: no carrier mode at or below {max_frequency_hz} Hz")
        from dataclasses import replace

        return replace(
            self,
            natural_frequency_hz=self.natural_frequency_hz[keep],
            damping=self.damping[keep],
            mode_shapes=self.mode_shapes[keep],
            participation=self.participation[keep],
            force_shapes=None if self.force_shapes is None else self.force_shapes[keep],
            surface=None if self.surface is None else self.surface.select_modes(keep),
        )


# --------------------------------------------------------------------------- equipment
#: what the solver needs of a unit (:func:`check_unit`); :class:`EquipmentUnit` is the modal one
UNIT_PROTOCOL = ("name", "interface_dofs", "n_modes", "apparent_mass_matrix", "attachment", "reference_dofs",
                 "total_mass_kg", "batch_shape")


@dataclass(frozen=True)
class EquipmentUnit:
    """Equipment unit described by its apparent mass at its interface (paper Sec. III.C, Eq. 16).

    The unit protocol (what :func:`~impmob_uq.solver.solve` uses, :data:`UNIT_PROTOCOL`; other
    unit classes, e.g. a measured apparent mass, implement the same attributes):

    * ``name``; ``interface_dofs``: the k carrier DOF labels the unit attaches to;
    * ``reference_dofs``: the d labels of the unit's own DOFs (its reference point's DOFs);
      the interface DOFs themselves unless the unit has an ``attachment``;
    * ``attachment``: ``None`` (the unit DOFs are the interface DOFs) or T (k, d), carrier
      interface motion = T @ unit-DOF motion (a rigid base on several feet,
      :mod:`impmob_uq.equipment.rigid`); the resultant on the unit is T^T F;
    * ``apparent_mass_matrix(omega)`` -> (*b, n_freq, d, d) complex [kg, kg m, kg m^2];
    * ``n_modes`` (0 allowed; modal-mass output channels only when > 0, and then the unit has
      ``natural_frequency_hz``, ``damping_ratio``, ``participation`` and ``mode_labels``);
    * ``total_mass_kg`` (or None) and ``batch_shape`` (leading sample axes).

    Parameters
    ----------
    name : str
        Unit name used in outputs and parameter names (``MEPED``).
    interface_dofs : sequence of str
        Carrier DOF labels the unit is attached to (1 to 6 without an ``attachment`` or a
        ``boundary_stiffness``; any number with either).
    natural_frequency_hz : array (..., n_modes) [Hz]
        Fixed-interface natural frequencies of the unit (n_modes = 0 allowed: a rigid unit).
    damping_ratio : array (..., n_modes) [-]
        Viscous modal damping ratios xi_n (Q = 1 / (2 xi)).
    participation : array (..., n_modes, d) [kg^1/2 (translations), kg^1/2 m (rotations)]
        Modal participation vectors L_n (rows of 1 x d, Eq. 16), over the unit DOFs
        (``reference_dofs``).
    residual_mass : array (..., d, d) [kg, kg m, kg m^2]
        Residual mass m_B of the higher modes (rigid mass minus the retained effective masses).
    total_mass_kg : float, optional [kg]
        Total mass, for reporting and force limits.
    mode_labels : sequence of str, optional
        Mode names (default ``f1``, ``f2``, ...).
    attachment : array (k, d), optional [-, m]
        T: motion of the k interface DOFs per unit motion of the d unit DOFs (the rigid-body
        transformation of a unit on several feet); full column rank. ``None``: T = I.
    reference_dofs : sequence of str, optional
        Labels of the d unit DOFs (e.g. ``"BOX.z"``, ``"BOX.rx"``); required with an
        ``attachment``; without one they are the interface DOFs (a given value is replaced).
    boundary_stiffness : array (..., d, d), optional [N/m, N, N m/rad]
        Stiffness K_bb of the unit's boundary DOFs with the fixed-interface modes held (the
        Guyan stiffness of a Craig-Bampton unit on several boundary points, symmetric positive
        semi-definite): the apparent mass gets the term -K_bb / omega^2. It acts on the absolute
        boundary motion, so the base's rigid-body motions must lie in its null space (as they do
        for the boundary stiffness of a free-free unit), else it is a spring to a fixed ground.
    """

    name: str
    interface_dofs: tuple[str, ...]
    natural_frequency_hz: np.ndarray
    damping_ratio: np.ndarray
    participation: np.ndarray
    residual_mass: np.ndarray
    total_mass_kg: float | None = None
    mode_labels: tuple[str, ...] | None = None
    attachment: np.ndarray | None = None
    reference_dofs: tuple[str, ...] | None = None
    boundary_stiffness: np.ndarray | None = None

    def __post_init__(self):
        s = object.__setattr__
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"unit.name: {self.name!r}; expected a non-empty string")
        nm = f"unit {self.name!r}"
        dofs = (self.interface_dofs,) if isinstance(self.interface_dofs, str) else tuple(self.interface_dofs)
        free_size = self.attachment is not None or self.boundary_stiffness is not None
        if not dofs or (len(dofs) > 6 and not free_size):
            raise ShapeError(f"{nm}.interface_dofs: {dofs!r}; expected 1 to 6 interface DOF labels (more only "
                             "with an attachment or a boundary_stiffness)")
        if len(set(dofs)) != len(dofs):
            raise InputError(f"{nm}.interface_dofs: {dofs!r} repeats a DOF; expected distinct DOFs")
        tmat = None
        if self.attachment is not None:
            tmat = _array(f"{nm}.attachment", self.attachment, ndim_min=2)
            if tmat.ndim != 2 or tmat.shape[0] != len(dofs):
                raise ShapeError(f"{nm}.attachment: shape {tmat.shape}; expected (k, d) with k = {len(dofs)} "
                                 f"interface DOFs {dofs}")
            if self.reference_dofs is None:
                raise InputError(f"{nm}.reference_dofs: missing; expected the labels of the {tmat.shape[1]} unit "
                                 "DOFs the attachment T maps to the interface DOFs")
        if tmat is None:  # the unit DOFs are the interface DOFs (a given value is replaced)
            refs = dofs
        else:
            refs = (self.reference_dofs,) if isinstance(self.reference_dofs, str) else tuple(
                str(r) for r in self.reference_dofs)
            if len(set(refs)) != len(refs):
                raise InputError(f"{nm}.reference_dofs: {refs!r} repeats a label; expected distinct labels")
        d = len(refs)
        if d > 6 and self.boundary_stiffness is None:
            raise ShapeError(f"{nm}.reference_dofs: {d} unit DOFs; expected 1 to 6 (more only with a "
                             "boundary_stiffness, a Craig-Bampton unit)")
        if tmat is not None:
            if tmat.shape[1] != d:
                raise ShapeError(f"{nm}.attachment: shape {tmat.shape}; expected ({len(dofs)}, {d}) for the "
                                 f"reference DOFs {refs}")
            sv = np.linalg.svd(tmat, compute_uv=False)
            rank = int(np.sum(sv > 1e-9 * max(float(sv[0]), 1e-300)))
            if rank < d:
                raise InputError(f"{nm}.attachment: rank {rank} < {d}; expected the feet to determine every unit DOF "
                                 f"{refs} (feet that coincide or lie on one line cannot carry rotations)")
            tmat.setflags(write=False)
        fn = _array(f"{nm}.natural_frequency_hz", self.natural_frequency_hz, ndim_min=1)
        _positive(f"{nm}.natural_frequency_hz", fn)
        n = fn.shape[-1]
        xi = _array(f"{nm}.damping_ratio", self.damping_ratio, ndim_min=0)
        xi = np.broadcast_to(xi, np.broadcast_shapes(xi.shape, fn.shape[-1:]))
        _positive(f"{nm}.damping_ratio", xi, allow_zero=True)
        ln = _array(f"{nm}.participation", self.participation, ndim_min=1)
        if ln.ndim == 1:
            ln = ln[:, None] if ln.size else ln.reshape(0, d)
        if ln.shape[-2:] != (n, d):
            raise ShapeError(
                f"{nm}.participation: shape {ln.shape}; expected (..., n_modes, d) = (..., {n}, {d}) for "
                f"{n} modes and unit DOFs {refs}"
            )
        mb = _array(f"{nm}.residual_mass", self.residual_mass, ndim_min=0)
        if mb.ndim == 0:
            mb = mb.reshape(1, 1)
        if mb.shape[-2:] != (d, d):
            raise ShapeError(f"{nm}.residual_mass: shape {mb.shape}; expected (..., {d}, {d})")
        _check_symmetric_psd(f"{nm}.residual_mass", mb, definite=False)
        if self.boundary_stiffness is not None:
            kb = _array(f"{nm}.boundary_stiffness", self.boundary_stiffness, ndim_min=2)
            if kb.shape[-2:] != (d, d):
                raise ShapeError(f"{nm}.boundary_stiffness: shape {kb.shape}; expected (..., {d}, {d})")
            _check_symmetric_psd(f"{nm}.boundary_stiffness", kb, definite=False)
            s(self, "boundary_stiffness", kb)
        s(self, "interface_dofs", dofs)
        s(self, "reference_dofs", refs)
        s(self, "attachment", tmat)
        s(self, "natural_frequency_hz", fn)
        s(self, "damping_ratio", xi)
        s(self, "participation", ln)
        s(self, "residual_mass", mb)
        if self.total_mass_kg is not None:
            m = float(self.total_mass_kg)
            if not np.isfinite(m) or m <= 0:
                raise InputError(f"{nm}.total_mass_kg: {self.total_mass_kg!r}; expected a finite mass > 0 kg")
            s(self, "total_mass_kg", m)
        s(self, "mode_labels", _labels(f"{nm}.mode_labels", self.mode_labels, n, "f"))

    @classmethod
    def from_modes(
        cls,
        name: str,
        interface_dof: str,
        modes: Sequence[tuple[float, float, float]],
        *,
        total_mass_kg: float | None = None,
        residual_mass_kg: float | None = None,
    ) -> "EquipmentUnit":
        """Single-DOF unit from ``(frequency Hz, effective mass kg, damping ratio)`` modes.

        The unit is a set of parallel oscillators on one interface DOF (paper Sec. III.G).
        The residual mass is ``residual_mass_kg`` if given, else ``total_mass_kg`` minus the sum
        of the effective masses, else zero.
        """
        modes = [tuple(m) for m in modes]
        if not modes:
            raise InputError(f"unit {name!r}.modes: empty; expected at least one (f_hz, m_eff_kg, zeta) mode")
        for i, m in enumerate(modes):
            if len(m) != 3:
                raise InputError(
                    f"unit {name!r}.modes[{i}]: {m!r}; expected (frequency_hz, effective_mass_kg, damping_ratio)"
                )
        arr = np.array(modes, dtype=float)
        meff = arr[:, 1]
        _positive(f"unit {name!r}.effective_mass_kg", meff)
        if residual_mass_kg is not None:
            mb = float(residual_mass_kg)
        elif total_mass_kg is not None:
            mb = float(total_mass_kg) - float(meff.sum())
            if mb < -1e-9 * float(total_mass_kg):
                raise InputError(
                    f"unit {name!r}.total_mass_kg: {total_mass_kg!r} kg is less than the sum of the effective "
                    f"masses {meff.sum():.6g} kg; expected total >= sum of effective masses"
                )
            mb = max(mb, 0.0)
        else:
            mb = 0.0
        if mb < 0:
            raise InputError(f"unit {name!r}.residual_mass_kg: {mb!r}; expected >= 0 kg")
        return cls(
            name=name,
            interface_dofs=(interface_dof,),
            natural_frequency_hz=arr[:, 0],
            damping_ratio=arr[:, 2],
            participation=np.sqrt(meff)[:, None],
            residual_mass=np.array([[mb]]),
            total_mass_kg=total_mass_kg,
        )

    @property
    def n_modes(self) -> int:
        return self.natural_frequency_hz.shape[-1]

    @property
    def n_dof(self) -> int:
        """d, the number of unit DOFs (``reference_dofs``; the interface DOFs without an attachment)."""
        return len(self.reference_dofs)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        shapes = [self.natural_frequency_hz.shape[:-1], self.damping_ratio.shape[:-1],
                  self.participation.shape[:-2], self.residual_mass.shape[:-2]]
        if self.boundary_stiffness is not None:
            shapes.append(self.boundary_stiffness.shape[:-2])
        return np.broadcast_shapes(*shapes)

    def apparent_mass_matrix(self, omega) -> np.ndarray:
        """Apparent mass M~(omega) of Eq. (16) over the unit DOFs [kg, kg m, kg m^2], shape
        (*b, n_freq, d, d) complex; with a ``boundary_stiffness`` K_bb, minus K_bb / omega^2."""
        from .physics.impedance import apparent_mass

        return apparent_mass(omega, self.natural_frequency_hz, self.damping_ratio, self.participation,
                             self.residual_mass, self.boundary_stiffness)

    @property
    def rigid_mass(self) -> np.ndarray:
        """Static (rigid) mass matrix m_B + sum L_n^T L_n [kg], shape (..., d, d) (Eq. 16 at omega = 0)."""
        ln = self.participation
        return self.residual_mass + np.einsum("...ni,...nj->...ij", ln, ln)


def check_unit(unit) -> None:
    """Check that ``unit`` implements the unit protocol (:data:`UNIT_PROTOCOL`, see
    :class:`EquipmentUnit`): the attributes exist and the attachment has shape
    (len(interface_dofs), len(reference_dofs)).

    Raises
    ------
    InputError
        Naming the unit, the missing attribute or the wrong shape.
    """
    name = getattr(unit, "name", None)
    missing = [a for a in UNIT_PROTOCOL if not hasattr(unit, a)]
    if missing:
        raise InputError(f"unit {name!r} ({type(unit).__name__}): lacks {missing}; expected a unit with "
                         f"{list(UNIT_PROTOCOL)} (see impmob_uq.model.EquipmentUnit)")
    k, d = len(tuple(unit.interface_dofs)), len(tuple(unit.reference_dofs))
    t = unit.attachment
    if t is None:
        if tuple(unit.reference_dofs) != tuple(unit.interface_dofs):
            raise InputError(f"unit {name!r}.reference_dofs: {tuple(unit.reference_dofs)!r}; expected the interface "
                             f"DOFs {tuple(unit.interface_dofs)!r} for a unit without an attachment")
    elif np.shape(t) != (k, d):
        raise ShapeError(f"unit {name!r}.attachment: shape {np.shape(t)}; expected ({k}, {d}) = (interface DOFs, "
                         "reference DOFs)")
    if int(unit.n_modes) < 0:
        raise InputError(f"unit {name!r}.n_modes: {unit.n_modes!r}; expected >= 0")
    if int(unit.n_modes) > 0:
        lacking = [a for a in ("natural_frequency_hz", "damping_ratio", "participation", "mode_labels")
                   if not hasattr(unit, a)]
        if lacking:
            raise InputError(f"unit {name!r}: {unit.n_modes} modes but no {lacking}; a unit with modes gives "
                             "them (for its modal-mass channels), else n_modes = 0")


# --------------------------------------------------------------------------- excitation
#: source kinds: base acceleration (Eq. 21), concentrated force (Eq. 22), acoustic pressure field
SOURCE_KINDS = ("base", "force", "acoustic")


@dataclass(frozen=True)
class Source:
    """One random excitation source.

    Parameters
    ----------
    kind : {"base", "force", "acoustic"}
        Base acceleration along a carrier base direction (Eq. 21), a concentrated force at a
        carrier force point (Eq. 22), or a random pressure field on the carrier surface (Eq. 22
        with the force distributed over ``Carrier.surface``, see :mod:`impmob_uq.physics.acoustic`).
    location : str
        The base direction label (``"z"``), force-point label, or ``"surface"`` (acoustic).
    psd : object with ``asd_at(f_hz)``
        Auto-spectral density: [g^2/Hz] for base acceleration, [N^2/Hz] for forces
        (e.g. :class:`impmob_uq.levels.spec.BreakpointSpec`), [Pa^2/Hz] for the acoustic
        pressure (e.g. :class:`impmob_uq.physics.acoustic.SplTable`).
    scale : float or (S,) array [-]
        Multiplier on the PSD (e.g. 10**(dB/10) for a level offset); per sample (an array along
        the batch axis) for an acoustic source only.
    field : AcousticField, required for (and only for) an acoustic source
    sound_speed_m_s : None or (S,) array [m/s]
        Per-sample sound speed of a batched acoustic source (``None``: the field's).
    acceptance : AcceptanceTable, optional
        The joint acceptances of the carrier surface under this field, precomputed once
        (:func:`impmob_uq.physics.acoustic.acceptance_table`); shipped with the source so that
        parallel workers do not recompute them. ``None``: computed (and cached) on first use.
    """

    kind: str
    location: str
    psd: Any
    scale: Any = 1.0
    field: Any = None
    sound_speed_m_s: Any = None
    acceptance: Any = _dc_field(default=None, repr=False, compare=False)

    def __post_init__(self):
        if self.kind not in SOURCE_KINDS:
            raise InputError(f"source.kind: {self.kind!r}; expected one of {SOURCE_KINDS}")
        if not hasattr(self.psd, "asd_at"):
            raise InputError(f"source {self.location!r}.psd: {self.psd!r}; expected a spectrum with asd_at(f_hz)")
        sc = np.asarray(self.scale, dtype=float)
        if sc.ndim > 1 or (sc.ndim == 1 and self.kind != "acoustic"):
            raise InputError(f"source {self.location!r}.scale: shape {sc.shape}; expected a number (a (S,) array "
                             "only for an acoustic source)")
        if not np.all(np.isfinite(sc)) or np.any(sc < 0):
            raise InputError(f"source {self.location!r}.scale: {self.scale!r}; expected a finite value >= 0")
        object.__setattr__(self, "scale", float(sc) if sc.ndim == 0 else sc)
        if self.kind == "acoustic":
            from .physics.acoustic import AcousticField

            if not isinstance(self.field, AcousticField):
                raise InputError(f"acoustic source {self.location!r}.field: {self.field!r}; expected an "
                                 "AcousticField (diffuse or plane_wave)")
            if self.sound_speed_m_s is not None:
                c = np.asarray(self.sound_speed_m_s, dtype=float)
                if c.ndim > 1 or not np.all(np.isfinite(c)) or np.any(c <= 0):
                    raise InputError(f"acoustic source sound_speed_m_s: {self.sound_speed_m_s!r}; expected "
                                     "values > 0 m/s")
                object.__setattr__(self, "sound_speed_m_s", c)
        elif self.field is not None or self.sound_speed_m_s is not None:
            raise InputError(f"source {self.kind} {self.location!r}: a field is only for an acoustic source")


@dataclass(frozen=True)
class Excitation:
    """Set of random sources (Eqs. 29-30) with optional coherence between them.

    Parameters
    ----------
    sources : sequence of Source
    coherence : array (n_src, n_src) complex, optional
        Normalized cross-spectral matrix rho (Hermitian, unit diagonal, positive semi-definite),
        constant over frequency: S_ij = rho_ij sqrt(S_ii S_jj). ``None`` = uncorrelated sources
        (the paper's assumption in Eqs. 29-30).
    """

    sources: tuple[Source, ...]
    coherence: np.ndarray | None = None

    def __post_init__(self):
        src = tuple(self.sources)
        if not src:
            raise InputError("excitation.sources: empty; expected at least one base or force source")
        object.__setattr__(self, "sources", src)
        if sum(s.kind == "acoustic" for s in src) > 1:
            raise InputError("excitation.sources: more than one acoustic source; expected at most one pressure "
                             "field (its spectrum and field model describe the whole load)")
        if self.coherence is not None:
            if any(s.kind == "acoustic" for s in src):
                raise InputError("excitation.coherence: given with an acoustic source; the acoustic field is "
                                 "uncorrelated with the other sources (its spatial coherence is the field model's)")
            rho = np.array(self.coherence, dtype=complex)
            n = len(src)
            if rho.shape != (n, n):
                raise ShapeError(f"excitation.coherence: shape {rho.shape}; expected ({n}, {n})")
            if not np.allclose(np.diag(rho), 1.0):
                raise InputError(f"excitation.coherence: diagonal {np.diag(rho)}; expected ones")
            if not np.allclose(rho, rho.conj().T):
                raise InputError("excitation.coherence: not Hermitian; expected rho_ij = conj(rho_ji)")
            if np.linalg.eigvalsh(rho).min() < -1e-10:
                raise InputError("excitation.coherence: not positive semi-definite; not a valid coherence matrix")
            object.__setattr__(self, "coherence", rho)

    @classmethod
    def base(cls, psd, direction: str = "z") -> "Excitation":
        """A single base-acceleration input [g^2/Hz] along ``direction``."""
        return cls((Source("base", direction, psd),))

    def input_psd(self, f_hz: np.ndarray) -> np.ndarray:
        """Source auto-PSDs in SI [(m/s^2)^2/Hz, N^2/Hz or Pa^2/Hz], shape (n_freq, n_src) (a per-sample
        acoustic scale is not included)."""
        from .units import G0

        cols = []
        for s in self.sources:
            val = np.asarray(s.psd.asd_at(f_hz), dtype=float) * (s.scale if np.ndim(s.scale) == 0 else 1.0)
            cols.append(val * (G0**2 if s.kind == "base" else 1.0))
        return np.stack(cols, axis=-1)


# --------------------------------------------------------------------------- coupled system
@dataclass(frozen=True)
class CoupledSystem:
    """A carrier with equipment units under an excitation.

    ``use_residual`` switches the static residual of Eq. (19)/(20) on or off.

    ``damped_residual`` (beyond the paper): give the truncated modes' quasi-static compliance
    the damping of the carrier's damping model instead of the real ``G_res`` of Eq. (20)
    (:func:`~impmob_uq.physics.mobility.residual_damping_factor`):

    * hysteretic: the truncated modes have the complex stiffness k (1 + j eta), so their
      compliance is ``G_res / (1 + j eta)``, eta the mean loss factor of the retained modes;
    * viscous with ``carrier.stiffness_damping_beta_s`` (Rayleigh, C = alpha M + beta K): a
      truncated mode's dynamic stiffness is omega_n^2 (1 + j omega beta) + j omega alpha -
      omega^2, so far below omega_n the compliance is ``G_res / (1 + j omega beta)`` (the
      alpha / omega_n^2 and omega^2 / omega_n^2 terms are what any static residual neglects);
      beta omega is not small (0.25 at 2 kHz for beta = 2e-5 s);
    * viscous modal damping without beta: a mode far above the band has the damping term
      2 xi omega / omega_n, small for the truncated modes, and the switch changes nothing.

    ``None`` (the default) switches it on where it acts: for a hysteretic carrier, and for a
    viscous carrier with a ``stiffness_damping_beta_s``. The CalculiX validation of the README
    (hysteretic panel, modes to 6 kHz) puts every unit within 0.21 % with it and within
    0.54-1.34 % without.
    """

    carrier: Carrier
    units: tuple  # EquipmentUnit or any unit of the protocol (check_unit)
    excitation: Excitation
    use_residual: bool = True
    damped_residual: bool | None = None
    _dof_map: dict = field(default=None, repr=False, compare=False)

    def __post_init__(self):
        units = tuple(self.units)
        object.__setattr__(self, "units", units)
        names = [u.name for u in units]
        if len(set(names)) != len(names):
            raise InputError(f"units: duplicate unit names {names}; expected unique names")
        used: dict[str, str] = {}
        for u in units:
            check_unit(u)
            for d in u.interface_dofs:
                self.carrier.dof_index(d)
                if d in used:
                    raise InputError(
                        f"unit {u.name!r}.interface_dofs: DOF {d!r} already used by unit {used[d]!r}; "
                        "expected each carrier DOF to carry at most one unit"
                    )
                used[d] = u.name
        for s in self.excitation.sources:
            if s.kind == "acoustic":
                if self.carrier.surface is None:
                    raise InputError(
                        "excitation source acoustic: the carrier has no surface data (mode shapes on a surface "
                        "grid with areas and normals); use a plate carrier, or a carrier file written by the FE "
                        "bridge with surface data (impmob_uq.fe.carrier.compute_carrier(..., with_surface=True)), see "
                        "docs/acoustic.md")
                continue
            labels = self.carrier.direction_labels if s.kind == "base" else self.carrier.force_labels
            if s.location not in labels:
                raise InputError(
                    f"excitation source {s.kind} {s.location!r}: not a carrier "
                    f"{'base direction' if s.kind == 'base' else 'force point'}; expected one of {list(labels)}"
                )
        if self.use_residual and self.carrier.static_compliance is None and self.carrier.residual is None:
            object.__setattr__(self, "use_residual", False)
        if self.damped_residual is None:
            object.__setattr__(self, "damped_residual", self.carrier.damping_model == "hysteretic"
                               or self.carrier.stiffness_damping_beta_s is not None)
        else:
            object.__setattr__(self, "damped_residual", bool(self.damped_residual))
        object.__setattr__(
            self, "_dof_map", {u.name: [self.carrier.dof_index(d) for d in u.interface_dofs] for u in units}
        )

    def unit_dof_indices(self, name: str) -> list[int]:
        return list(self._dof_map[name])
