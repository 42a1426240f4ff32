"""Coupled impedance/mobility solve of a :class:`~impmob_uq.model.CoupledSystem`.

One call evaluates Eqs. (13)-(30) for every frequency and every sample of a batched model:
carrier receptance -> interface accelerance (+ static residual) -> unit apparent masses ->
transfer functions -> output PSDs. No eigen-solution of the coupled system is needed.

Output channels (one column each of :attr:`CoupledResponse.psd`), addressed by
:meth:`Channels.index` ``(unit, quantity, dof)``; the units follow the DOF kind
(:attr:`~impmob_uq.model.Carrier.interface_dof_kinds`), translation / rotation:

* ``<unit>/accel/<dof>``  coupled interface acceleration [g^2/Hz] / [(rad/s^2)^2/Hz]
* ``<unit>/force/<dof>``  coupled interface force [N^2/Hz] / moment [(N m)^2/Hz]
* ``<unit>/modal/<mode>`` absolute acceleration of an equipment modal mass along its
  participation direction [g^2/Hz]: ``T_n (L_n . U1) / |L_n|`` (Eq. 2 on the coupled motion);
  [(rad/s^2)^2/Hz] for a unit attached by rotation DOFs only
* ``<unit>/free_accel/<dof>`` bare-carrier (uncoupled) acceleration at the unit's DOF
* ``<dof>/accel`` acceleration of a carrier DOF that carries no unit

A unit attached through a rigid-body transformation T (a unit on several feet,
:attr:`~impmob_uq.model.EquipmentUnit.attachment`) has ``accel`` and ``force`` on each foot's
carrier DOFs (e.g. ``BOX/accel/BOX.f1.z``, the force the foot transmits), and on its reference
DOFs (:attr:`~impmob_uq.model.EquipmentUnit.reference_dofs`, e.g. ``BOX.z``, ``BOX.rx``):

* ``<unit>/ref_accel/<ref dof>`` acceleration of the unit's reference point (its rigid base)
* ``<unit>/ref_force/<ref dof>`` resultant force / moment of the feet forces about the
  reference point, T^T F

(``Channels.index(unit, "ref_accel", dof=<ref dof>)``); its ``modal`` channels use the reference
motion. A unit without modes (``n_modes = 0``, e.g. a measured apparent mass) has no ``modal``
channels.

Accelerations on translation DOFs are converted from m/s^2 to g; on rotation DOFs they stay in
rad/s^2 (there is no g of a rotation).
"""

from __future__ import annotations

import os
import threading
import warnings
from dataclasses import dataclass, field, replace

import numpy as np
import pandas as pd

from .errors import InputError
from .model import CoupledSystem, EquipmentUnit, dof_kind_of_label
from .physics.coupling import (
    choose_solve_space,
    constrained_transfer_functions,
    residual_factors,
    woodbury_transfer_functions,
)
from .physics.impedance import apparent_mass, modal_transmissibility
from .physics.mobility import (
    free_interface_acceleration,
    free_interface_acceleration_force,
    interface_accelerance,
    modal_receptance,
    residual_damping_factor,
)
from .physics.response import response_psd
from .physics.spectral import trapezoid_weights
from .units import G0

try:
    from .physics.fused import PsdRequest, fused_transfer_functions

    HAVE_FUSED = os.environ.get("IMPMOB_UQ_NUMBA", "1") != "0"
except ImportError:  # numba not installed: numpy path
    HAVE_FUSED = False

#: (psd_unit, rms_unit) of a channel by its quantity and the kind of its DOF
CHANNEL_UNITS = {
    ("accel", "translation"): ("g^2/Hz", "g"),
    ("accel", "rotation"): ("(rad/s^2)^2/Hz", "rad/s^2"),
    ("force", "translation"): ("N^2/Hz", "N"),
    ("force", "rotation"): ("(N m)^2/Hz", "N m"),
}
#: PSD divisor of an acceleration-type channel, SI -> output unit, by DOF kind
ACCEL_PSD_DIVISOR = {"translation": G0**2, "rotation": 1.0}


class TruncationWarning(UserWarning):
    """Carrier modes stop too low for the analysis band and no static residual is used."""


def check_frequency_grid(f_hz) -> np.ndarray:
    """Validate an analysis grid: 1-D, finite, positive, strictly increasing [Hz]."""
    f = np.asarray(f_hz, dtype=float)
    if f.ndim == 1 and f.size >= 2 and 0.0 < f[0] and f[-1] < np.inf and (np.diff(f) > 0).all():
        return f  # increasing from a positive first to a finite last frequency: all finite and > 0
    if f.ndim != 1 or f.size < 2:
        raise InputError(f"frequency grid: shape {f.shape}; expected a 1-D grid of at least 2 frequencies [Hz]")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        bad = float(f[~np.isfinite(f) | (f <= 0)][0])
        raise InputError(f"frequency grid: value {bad!r}; expected finite frequencies > 0 Hz")
    d = np.diff(f)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise InputError(
            f"frequency grid: f[{i + 1}] = {float(f[i + 1])!r} Hz follows f[{i}] = {float(f[i])!r} Hz; "
            "expected strictly increasing frequencies"
        )
    return f


def check_sample_grids(f_hz, batch_shape=()) -> np.ndarray:
    """Validate per-sample frequencies (*b, E) [Hz]: at least 2-D, finite, > 0, the leading axes
    broadcasting with the system's batch shape (each row is one sample's own points, in any order:
    the solve is pointwise in frequency)."""
    f = np.asarray(f_hz, dtype=float)
    if f.ndim < 2 or f.shape[-1] < 1:
        raise InputError(f"frequency grid: shape {f.shape}; expected per-sample frequencies (*batch, E) with E >= 1")
    if not np.all(np.isfinite(f)) or np.any(f <= 0):
        bad = float(f[~np.isfinite(f) | (f <= 0)][0])
        raise InputError(f"frequency grid: value {bad!r}; expected finite frequencies > 0 Hz")
    try:
        np.broadcast_shapes(f.shape[:-1], tuple(batch_shape))
    except ValueError:
        raise InputError(f"frequency grid: per-sample shape {f.shape}; expected leading axes that broadcast with "
                         f"the system's batch shape {tuple(batch_shape)} (one row of frequencies per sample)") from None
    return f


@dataclass(frozen=True)
class Channels:
    """Metadata of the output channels (one row per column of the PSD array).

    ``table`` columns: ``channel`` (the name, e.g. ``"MEPED/accel/MEPED.z"``), ``unit`` (unit
    name, ``""`` for a carrier DOF without a unit), ``quantity`` (``accel``, ``force``,
    ``modal``, ``free_accel``, ``ref_accel``, ``ref_force``), ``item`` (the DOF label, or the
    mode label of a ``modal`` channel), ``dof`` (the carrier DOF label, the unit's reference
    DOF label for ``ref_accel``/``ref_force``, ``""`` for ``modal``), ``psd_unit``, ``rms_unit``.
    """

    table: pd.DataFrame
    _keys: dict = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        t = self.table
        keys = {}
        if {"unit", "quantity", "item"} <= set(t.columns):
            for i, (u, q, item) in enumerate(zip(t["unit"].tolist(), t["quantity"].tolist(), t["item"].tolist())):
                keys.setdefault((str(u), str(q), str(item)), i)
        object.__setattr__(self, "_keys", keys)

    @property
    def names(self) -> list[str]:
        return list(self.table["channel"])

    def _copy(self) -> Channels:
        """A copy with its own table, made on first access to it (the lookup keys, never changed
        after construction, shared)."""
        c = object.__new__(_CopiedChannels)
        object.__setattr__(c, "_source", self)
        object.__setattr__(c, "_keys", self._keys)
        return c

    def index(self, unit: str | None, quantity: str, dof: str | None = None, *, mode: str | None = None) -> int:
        """Column of one channel.

        Parameters
        ----------
        unit : str or None
            Unit name; ``None`` or ``""`` for the acceleration of a carrier DOF without a unit.
        quantity : {"accel", "force", "free_accel", "modal", "ref_accel", "ref_force"}
        dof : str
            Carrier DOF label (``"MEPED.z"``), for every quantity but ``"modal"``; the unit's
            reference DOF label (``"BOX.rx"``) for ``"ref_accel"`` and ``"ref_force"``.
        mode : str
            Mode label (``"f1"``) of a ``"modal"`` channel.

        Raises
        ------
        InputError
            No such channel (the message lists the unit's channels).
        """
        if quantity == "modal":
            if mode is None or dof is not None:
                raise InputError(f"channel ({unit!r}, 'modal'): give mode=<mode label> (and no dof)")
            item = mode
        else:
            if dof is None or mode is not None:
                raise InputError(f"channel ({unit!r}, {quantity!r}): give dof=<carrier DOF label> (and no mode)")
            item = dof
        key = ("" if unit is None else str(unit), str(quantity), str(item))
        try:
            return self._keys[key]
        except KeyError:
            have = [n for n, u in zip(self.table["channel"], self.table["unit"]) if u == key[0]]
            raise InputError(
                f"channel (unit={unit!r}, quantity={quantity!r}, {'mode' if quantity == 'modal' else 'dof'}="
                f"{item!r}): not an output; the outputs of unit {key[0]!r} are {have}"
            ) from None

    def indices(self, unit: str | None = None, quantity: str | None = None, dof: str | None = None,
                mode: str | None = None) -> np.ndarray:
        """Columns of every channel matching the given keys (``None`` = any), in table order."""
        t = self.table
        m = np.ones(len(t), dtype=bool)
        for col, want in (("unit", unit), ("quantity", quantity), ("dof", dof)):
            if want is not None:
                m &= (t[col] == want).to_numpy()
        if mode is not None:
            m &= ((t["quantity"] == "modal") & (t["item"] == mode)).to_numpy()
        return np.flatnonzero(m)

    def index_of_name(self, name: str) -> int:
        """Column of the channel called ``name`` (e.g. ``"MEPED/accel/MEPED.z"``)."""
        hit = np.flatnonzero((self.table["channel"] == name).to_numpy())
        if hit.size == 0:
            raise InputError(f"channel {name!r}: not an output; channels are {self.names}")
        return int(hit[0])


class _CopiedChannels(Channels):
    """:meth:`Channels._copy`: the table is copied from the source's the first time it is read,
    so that a solve whose caller never reads it (the runner) does not pay for the copy."""

    @property
    def table(self) -> pd.DataFrame:
        t = self.__dict__.get("_table")
        if t is None:
            t = self._source.table.copy()
            object.__setattr__(self, "_table", t)
            object.__setattr__(self, "_source", None)
        return t


@dataclass(frozen=True)
class CoupledResponse:
    """Result of :func:`solve`.

    Attributes
    ----------
    f_hz : (n_freq,) [Hz]
    psd : (*b, n_freq, n_channels) [per channel, ``channels.table.psd_unit``: g^2/Hz, N^2/Hz,
        (rad/s^2)^2/Hz or (N m)^2/Hz]
    channels : Channels
    h_accel, h_force : (*b, n_freq, n_dof, n_src) complex or None
        Interface acceleration [-] / force [N/(m/s^2)] per unit source (per base acceleration in
        m/s^2, or per N of external force), kept when ``keep_transfer=True`` (not for an
        excitation with an acoustic source: its load is a cross-spectrum, not a source column).
    h_free : (*b, n_freq, n_dof, n_src) complex or None
        Bare-carrier interface acceleration per unit source (``keep_transfer=True``).
    h_reference : dict or None
        Unit name -> (*b, n_freq, d, n_src) complex: the reference-point motion of each unit with
        an attachment (``keep_transfer=True``).
    path_psd : dict or None
        With an acoustic source and ``keep_paths=True``: the PSD of each load path, ``"acoustic"``
        and ``"mechanical"`` (base and force sources), same shape as ``psd``; the paths are
        uncorrelated, so ``psd`` is their sum.
    mean_square : (*b, n_channels) or None
        With ``solve(..., mean_square_weights=w)``: ``np.sum(psd * w[:, None], axis=-2)``, bit
        for bit (with the trapezoid weights, the runner's mean squares; [``rms_unit``^2]).
    """

    f_hz: np.ndarray
    psd: np.ndarray
    channels: Channels
    h_accel: np.ndarray | None = None
    h_force: np.ndarray | None = None
    h_free: np.ndarray | None = None
    path_psd: dict | None = None
    h_reference: dict | None = None
    mean_square: np.ndarray | None = None

    def grms(self) -> np.ndarray:
        """rms of every channel [``rms_unit``], shape (*b, n_channels) (trapezoidal rule over the grid)."""
        return _trapezoid_rms(self.f_hz, self.psd)

    def rms_table(self) -> pd.DataFrame:
        """Per-channel rms of an unbatched response as a table."""
        if self.psd.ndim != 2:
            raise InputError("rms_table: only for an unbatched response; use grms() for batches")
        t = self.channels.table.copy()
        t["rms"] = self.grms()
        return t

    def path_grms(self) -> dict[str, np.ndarray]:
        """rms of every channel per load path (``path_psd``), each (*b, n_channels)."""
        if self.path_psd is None:
            raise InputError("path_grms: no load paths kept; solve an excitation with an acoustic source and "
                             "keep_paths=True")
        return {k: _trapezoid_rms(self.f_hz, v) for k, v in self.path_psd.items()}

    def channel_psd(self, name: str) -> np.ndarray:
        """PSD of the channel called ``name``, shape (*b, n_freq)."""
        return self.psd[..., self.channels.index_of_name(name)]


def _trapezoid_rms(f_hz, psd) -> np.ndarray:
    """sqrt of the trapezoid rule along the frequency axis (-2) of ``psd`` (*b, n_freq, n_channels),
    as the weighted sum with :func:`~impmob_uq.physics.spectral.trapezoid_weights` and numpy's
    sequential summation that the runner's reduction uses (the same numbers for a nominal and a
    sample of the same PSD; 8x cheaper than ``np.trapezoid``'s temporaries on a batch)."""
    w = trapezoid_weights(np.asarray(f_hz, float))
    return np.sqrt(np.sum(psd * w[:, None], axis=-2))


def _modal_kind(system: CoupledSystem, unit: EquipmentUnit) -> str:
    """Kind of a unit's modal-mass channels: rotation only for a unit on rotation DOFs only (its
    reference DOFs for an attached unit)."""
    if unit.attachment is not None:
        kinds = {dof_kind_of_label(d) for d in unit.reference_dofs}
    else:
        kinds = {system.carrier.interface_dof_kinds[i] for i in system.unit_dof_indices(unit.name)}
    return "rotation" if kinds == {"rotation"} else "translation"


def _modal_units(units) -> list:
    """The units with modes (the ones with modal-mass channels)."""
    return [u for u in units if int(u.n_modes) > 0]


def _fused_ok(units) -> bool:
    """The fused kernel takes plain modal units only: EquipmentUnits with modes, no attachment and
    no boundary stiffness (every other unit goes the numpy path, the same numbers)."""
    return all(isinstance(u, EquipmentUnit) and type(u).apparent_mass_matrix is EquipmentUnit.apparent_mass_matrix
               and u.attachment is None and u.boundary_stiffness is None and u.n_modes > 0 for u in units)


def build_channels(system: CoupledSystem, include_free: bool = True, include_modal: bool = True) -> Channels:
    """The output channels of ``system`` (order of the PSD columns, see the module docstring).

    Built once per structure of the system (labels, units, their modes and attachments; not the
    sample values, see :func:`_structure`); each call returns its own copy of the table.
    """
    return _structure(system, include_free, include_modal).channels._copy()


def _build_channels(system: CoupledSystem, include_free: bool, include_modal: bool) -> Channels:
    """:func:`build_channels` without the cache."""
    kind = dict(zip(system.carrier.dof_labels, system.carrier.interface_dof_kinds))
    rows = []
    used = set()

    def row(name, unit, quantity, item, dof, dof_kind):
        rows.append((name, unit, quantity, item, dof)
                    + CHANNEL_UNITS["force" if quantity in ("force", "ref_force") else "accel", dof_kind])

    for u in system.units:
        for d in u.interface_dofs:
            row(f"{u.name}/accel/{d}", u.name, "accel", d, d, kind[d])
            used.add(d)
        for d in u.interface_dofs:
            row(f"{u.name}/force/{d}", u.name, "force", d, d, kind[d])
        if u.attachment is not None:
            for q in ("ref_accel", "ref_force"):
                for d in u.reference_dofs:
                    row(f"{u.name}/{q}/{d}", u.name, q, d, d, dof_kind_of_label(d))
        if include_modal and int(u.n_modes) > 0:
            mk = _modal_kind(system, u)
            for m in u.mode_labels:
                row(f"{u.name}/modal/{m}", u.name, "modal", m, "", mk)
        if include_free:
            for d in u.interface_dofs:
                row(f"{u.name}/free_accel/{d}", u.name, "free_accel", d, d, kind[d])
    for d in system.carrier.dof_labels:
        if d not in used:
            row(f"{d}/accel", "", "accel", d, d, kind[d])
    return Channels(pd.DataFrame(rows, columns=["channel", "unit", "quantity", "item", "dof", "psd_unit", "rms_unit"]))


def _accel_divisors(system: CoupledSystem) -> tuple[np.ndarray, np.ndarray]:
    """PSD divisors SI -> output unit of the interface DOFs (p,) and of the unit modes (n_unit_modes,)."""
    dof = np.array([ACCEL_PSD_DIVISOR[k] for k in system.carrier.interface_dof_kinds])
    modal = np.array([ACCEL_PSD_DIVISOR[_modal_kind(system, u)] for u in _modal_units(system.units)
                      for _ in range(u.n_modes)])
    return dof, modal


def _ref_divisors(system: CoupledSystem) -> np.ndarray:
    """PSD divisors of the reference-DOF accelerations of the attached units (n_ref,)."""
    return np.array([ACCEL_PSD_DIVISOR[dof_kind_of_label(d)] for u in system.units if u.attachment is not None
                     for d in u.reference_dofs])


def _channel_columns(system, idx, include_modal, include_free) -> np.ndarray:
    """Column of each channel (order of :func:`build_channels`) in
    [accel(p) | force(p) | modal | free(p) | ref_accel(n_ref) | ref_force(n_ref)]."""
    p = system.carrier.n_dof
    n_modal = sum(u.n_modes for u in _modal_units(system.units)) if include_modal else 0
    n_free = p if include_free else 0
    n_ref = sum(len(u.reference_dofs) for u in system.units if u.attachment is not None)
    cols, off, roff = [], 0, 0
    used = set()
    for u, ix in zip(system.units, idx):
        cols += list(ix)
        cols += [p + i for i in ix]
        if u.attachment is not None:
            d = len(u.reference_dofs)
            base = 2 * p + n_modal + n_free
            cols += list(range(base + roff, base + roff + d))
            cols += list(range(base + n_ref + roff, base + n_ref + roff + d))
            roff += d
        nm = int(u.n_modes)
        if include_modal and nm > 0:
            cols += list(range(2 * p + off, 2 * p + off + nm))
            off += nm
        if include_free:
            cols += [2 * p + n_modal + i for i in ix]
        used.update(ix)
    cols += [i for i in range(p) if i not in used]
    return np.asarray(cols, dtype=np.int64)


def _psd_columns(system, idx, channels, include_modal, include_free):
    """Channel column of each DOF's acceleration/force/free acceleration and of each unit mode
    (-1 = not an output), for the compiled kernel's PSD mode, and each column's scale (SI ->
    output unit: 1/g0^2 for accelerations on translation DOFs, else 1)."""
    p = system.carrier.n_dof
    labels = system.carrier.dof_labels
    cols = -np.ones((3, p), dtype=np.int64)
    modal = []
    for u, ix in zip(system.units, idx):
        for d, i in zip(u.interface_dofs, ix):
            cols[0, i] = channels.index(u.name, "accel", d)
            cols[1, i] = channels.index(u.name, "force", d)
            if include_free:
                cols[2, i] = channels.index(u.name, "free_accel", d)
        modal += [channels.index(u.name, "modal", mode=m) if include_modal else -1 for m in u.mode_labels]
    unit_dofs = {i for ix in idx for i in ix}
    for i, d in enumerate(labels):
        if i not in unit_dofs:
            cols[0, i] = channels.index(None, "accel", d)
    modal = np.asarray(modal, dtype=np.int64)
    scale = np.ones(len(channels.names))
    div_dof, div_modal = _accel_divisors(system)
    for row in (0, 2):
        ok = cols[row] >= 0
        scale[cols[row][ok]] = 1.0 / div_dof[ok]
    scale[modal[modal >= 0]] = 1.0 / div_modal[modal >= 0]
    return cols, modal, scale


class _Structure:
    """What the output bookkeeping of a solve needs that depends only on the system's structure:
    the channels, and (lazily) the compiled kernel's PSD columns (:func:`_psd_columns`)."""

    __slots__ = ("_psd_cols", "channels")

    def __init__(self, channels: Channels):
        self.channels = channels
        self._psd_cols = None

    def psd_columns(self, system, idx, include_modal, include_free):
        if self._psd_cols is None:
            self._psd_cols = _psd_columns(system, idx, self.channels, include_modal, include_free)
        return self._psd_cols


#: structure key (:func:`_structure_key`) -> :class:`_Structure`; at most _STRUCTURE_CACHE_SIZE entries
_STRUCTURE_CACHE: dict = {}
_STRUCTURE_CACHE_SIZE = 64
_STRUCTURE_LOCK = threading.Lock()


def _structure_key(system: CoupledSystem, include_free: bool, include_modal: bool) -> tuple:
    """Everything :func:`_build_channels` and :func:`_psd_columns` read from ``system``: DOF labels
    and kinds, and per unit its name, interface DOFs, reference DOFs (attached units) and mode
    labels (none for a unit without modes, which need not have any)."""
    car = system.carrier
    units = tuple((str(u.name), tuple(u.interface_dofs), None if u.attachment is None else tuple(u.reference_dofs),
                   tuple(u.mode_labels) if int(u.n_modes) > 0 else ()) for u in system.units)
    return bool(include_free), bool(include_modal), tuple(car.dof_labels), tuple(car.interface_dof_kinds), units


def _structure(system: CoupledSystem, include_free: bool, include_modal: bool) -> _Structure:
    """The cached :class:`_Structure` of ``system`` (built on first use; a solve of samples of the
    same model reuses it: the pandas table is the largest part of a small solve's overhead)."""
    key = _structure_key(system, include_free, include_modal)
    hit = _STRUCTURE_CACHE.get(key)
    if hit is None:
        hit = _Structure(_build_channels(system, include_free, include_modal))
        with _STRUCTURE_LOCK:
            while len(_STRUCTURE_CACHE) >= _STRUCTURE_CACHE_SIZE:
                _STRUCTURE_CACHE.pop(next(iter(_STRUCTURE_CACHE)))
            _STRUCTURE_CACHE[key] = hit
    return hit


def _truncation_check(system: CoupledSystem, f_max: float) -> None:
    top = float(np.min(np.max(system.carrier.natural_frequency_hz, axis=-1)))
    if not system.use_residual and top < 1.5 * f_max:
        warnings.warn(
            f"carrier modes stop at {top:.1f} Hz, below 1.5 x the top analysis frequency "
            f"({f_max:.1f} Hz), and no static residual is used: the coupled response may be badly "
            "converged (give carrier.static_compliance, or more modes)",
            TruncationWarning,
            stacklevel=3,
        )


def _source_columns(car, exc):
    """Per source: (rigid shape column (p,), modal column (n, p) with A0 = R + w^2 sum_n h_n Q_n)."""
    cols = []
    for s in exc.sources:
        if s.kind == "base":
            r = car.direction_labels.index(s.location)
            q = car.mode_shapes * car.participation[..., :, r:r + 1]  # (*b, n, p): phi_ni L_nr (Eq. 21)
            cols.append((car.rigid_shapes[r], q))
        else:
            j = car.force_labels.index(s.location)
            q = -car.mode_shapes * car.force_shapes[..., :, j:j + 1]  # (*b, n, p): -phi_ni phi_ex (Eq. 22)
            cols.append((np.zeros(car.n_dof), q))
    return cols


def _numpy_transfer(omega, car, exc, g_res, g_res_factor, blocks, idx, attachments=None, residual=None):
    """Reference numpy path: Eqs. (13), (18)-(22), (25)-(28) with batched arrays; the constrained
    form for units with an attachment (:func:`~impmob_uq.physics.coupling.constrained_transfer_functions`).
    ``residual = (U, s)`` (:func:`~impmob_uq.physics.coupling.residual_factors`) selects the
    modal-space (Woodbury) solve of plain units instead of the interface-space one.

    Returns h_force, h_accel, a0 and the unit-DOF motion of each unit (list)."""
    h = modal_receptance(omega, car.natural_frequency_hz, car.damping, car.damping_model)
    acc = None if residual is not None else interface_accelerance(omega, h, car.mode_shapes, g_res, g_res_factor)
    cols = []
    a0_base = None
    for s in exc.sources:
        if s.kind == "base":
            if a0_base is None:
                a0_base = free_interface_acceleration(omega, h, car.mode_shapes, car.participation, car.rigid_shapes)
            cols.append(a0_base[..., car.direction_labels.index(s.location)])
        else:
            j = car.force_labels.index(s.location)
            cols.append(free_interface_acceleration_force(omega, h, car.mode_shapes,
                                                          car.force_shapes[..., j:j + 1])[..., 0])
    lead = np.broadcast_shapes(*[c.shape[:-2] for c in cols])
    a0 = np.stack([np.broadcast_to(c, lead + c.shape[-2:]) for c in cols], axis=-1)
    if blocks and residual is not None:
        h_force, h_accel = woodbury_transfer_functions(omega, h, car.mode_shapes, blocks, idx, a0, *residual,
                                                       residual_factor=g_res_factor)
        h_unit = [h_accel[..., np.asarray(ix), :] for ix in idx]
    elif blocks:
        atts = [None] * len(blocks) if attachments is None else attachments
        h_force, h_accel, h_unit = constrained_transfer_functions(blocks, idx, atts, acc, a0)
    else:
        h_force, h_accel, h_unit = np.zeros_like(a0), a0, []
    return h_force, h_accel, a0, h_unit


#: values of ``solve(..., solve_space=)``
SOLVE_SPACES = ("interface", "modal")


def _modal_residual(system, g_res, solve_space):
    """The residual factors (U, s) when the coupled solve goes the modal (Woodbury) way, else None.

    Automatic (``solve_space=None``): plain units only (no attachment), and the modal space of
    size N = modes + rank(G_res) costs less per frequency than the interface space
    (:func:`~impmob_uq.physics.coupling.choose_solve_space`); G_res is factorised only when
    the modes alone would make the modal space the cheaper one.
    """
    if solve_space is not None and solve_space not in SOLVE_SPACES:
        raise InputError(f"solve_space: {solve_space!r}; expected one of {SOLVE_SPACES} or None (automatic)")
    if solve_space == "interface" or not system.units:
        return None
    plain = all(u.attachment is None for u in system.units)
    if not plain:
        if solve_space == "modal":
            raise InputError("solve_space: 'modal' needs units without an attachment (units on feet take the "
                             "constrained interface form); use None or 'interface'")
        return None
    car = system.carrier
    idx = [system.unit_dof_indices(u.name) for u in system.units]
    if solve_space is None and choose_solve_space(car.n_dof, car.n_modes, idx) == "interface":
        return None
    u, s = residual_factors(g_res)
    r = 0 if u is None else u.shape[-1]
    if solve_space is None and choose_solve_space(car.n_dof, car.n_modes + r, idx) == "interface":
        return None
    return (None, None) if u is None else (u, s)


def _compiled_transfer(omega, car, exc, g_res, g_res_factor, units, idx, psd_request=None, stop_after=None,
                       lead=None):
    """The same quantities from the fused numba kernel (:mod:`impmob_uq.physics.fused`); ``lead``:
    the batch shape of the carrier, the units and the grid's leading axes broadcast (computed
    when not given).

    ``omega`` (F,) is a common grid; (*b, F) is each sample's own frequencies (``solve`` with
    per-sample ``f_hz``), and then ``psd_request``'s input PSDs (*b, F, n_src) and weights
    (*b, F) are at those frequencies: all three go to the kernel as (S, ...), or (1, ...) when
    they are the same for every sample."""
    F = omega.shape[-1]
    if lead is None:
        lead = np.broadcast_shapes(car.batch_shape, *[u.batch_shape for u in units], omega.shape[:-1])
    S = int(np.prod(lead)) if lead else 1
    n, p = car.n_modes, car.n_dof

    def flat(arr, trailing):
        """(*b, *trailing) -> (1 or S, *trailing) without copying unbatched arrays."""
        if arr.ndim == len(trailing):
            return arr[None]
        return np.broadcast_to(arr, lead + trailing).reshape((S,) + trailing)

    def rows(arr, trailing):
        """A per-sample frequency array (*b, *trailing) as (1 or S, *trailing): (1, ...) when its
        leading axes hold one row (the same frequencies for every sample); C-contiguous and
        writable, the kernels' array types of a common grid (a read-only broadcast view would
        compile, and then load, another specialization of each kernel)."""
        arr = np.asarray(arr)
        arr = arr.reshape((1,) + trailing) if arr.size == int(np.prod(trailing)) else flat(arr, trailing)
        return np.require(arr, requirements=["C", "W"])

    per_sample = omega.ndim > 1
    if per_sample:
        omega = rows(omega, (F,))
        if psd_request is not None:
            s_in = rows(psd_request.input_psd, (F, psd_request.input_psd.shape[-1]))
            wts = psd_request.weights
            psd_request = psd_request._replace(input_psd=s_in, weights=None if wts is None else rows(wts, (F,)))

    wn = 2 * np.pi * flat(car.natural_frequency_hz, (n,))
    wn = np.broadcast_to(wn, (S, n))
    damp = np.broadcast_to(flat(car.damping, (n,)), (S, n))
    if car.damping_model == "viscous":
        dc1, dc0 = 2 * damp * wn, np.zeros_like(wn)
    else:
        dc1, dc0 = np.zeros_like(wn), damp * wn**2
    phi = flat(car.mode_shapes, (n, p))
    pp = phi[..., :, None] * phi[..., None, :]
    gres = np.zeros((1, p, p)) if g_res is None else flat(g_res, (p, p))
    cols = _source_columns(car, exc)
    rr = np.stack([c[0] for c in cols], axis=-1).astype(complex)
    qs = [flat(c[1], (n, p)) for c in cols]
    sq = max(q.shape[0] for q in qs)
    qq = np.stack([np.broadcast_to(q, (sq, n, p)) for q in qs], axis=-1)
    grf = None if g_res_factor is None else (rows if per_sample else flat)(np.asarray(g_res_factor), (F,))
    hf, hu, a0, hm, psd, ms = fused_transfer_functions(omega, wn**2, dc1, dc0, pp, gres, qq, rr, list(units), idx,
                                                       psd_request=psd_request, gres_factor=grf,
                                                       **({} if stop_after is None else {"stop_after": stop_after}))
    if psd is not None:
        return None, None, None, None, psd.reshape(lead + psd.shape[1:]), (
            None if ms is None else ms.reshape(lead + ms.shape[1:]))
    shape = lead + hf.shape[1:]
    return hf.reshape(shape), hu.reshape(shape), a0.reshape(shape), hm.reshape(lead + hm.shape[1:]), None, None


def solve(
    system: CoupledSystem,
    f_hz,
    *,
    keep_transfer: bool = False,
    include_free: bool = True,
    include_modal: bool = True,
    check_truncation: bool = True,
    use_compiled: bool | None = None,
    keep_paths: bool = False,
    solve_space: str | None = None,
    psd_scale=None,
    mean_square_weights=None,
) -> CoupledResponse:
    """Coupled response of ``system`` on the grid ``f_hz`` [Hz], Eqs. (13)-(30).

    Batched models (arrays with leading sample axes) are solved in one vectorized pass; the
    result's arrays then carry the same leading axes. ``use_compiled`` selects the fused numba
    kernel (default: when numba is installed); the numpy path gives the same numbers to 1e-12.

    **Per-sample frequencies**: ``f_hz`` of shape (*b, E), one row of E frequencies per sample of
    a batched system (leading axes broadcasting with its batch shape; any order within a row), is
    solved by the compiled kernel or the numpy path, chosen as for a 1-D grid (each row its own
    grid), with the same arithmetic as a loop of single-sample solves (to 1e-12). It works for
    every unit and input whose frequency dependence is evaluated pointwise: modal carriers,
    effective-mass units, measured apparent masses (interpolated at each sample's points),
    breakpoint-spec and flat inputs, and an acoustic source (:func:`acoustic_psd` at each
    sample's points; equal to single-grid solves to 1e-10). ``mean_square_weights`` then has
    the shape of ``f_hz``; the response's ``f_hz`` is the 2-D array (its ``grms`` needs a
    common grid).

    An acoustic source (a pressure field on ``carrier.surface``) is solved by
    :func:`acoustic_psd` and added to the response to the other sources (uncorrelated load
    paths); ``keep_paths=True`` keeps each path's PSD (``CoupledResponse.path_psd``).

    ``solve_space`` picks the space of the per-frequency solve: ``"interface"`` (k x k, k
    interface DOFs), ``"modal"`` (Woodbury in the carrier's modes plus the static residual's
    rank, N x N; plain units only) or ``None``: the cheaper of the two
    (:func:`~impmob_uq.physics.coupling.choose_solve_space`). The modal form runs on numpy;
    both give the same numbers to rounding. Not used with an acoustic source.

    ``psd_scale`` (*b,) multiplies each sample's output PSDs, ``psd * psd_scale[..., None, None]``
    (the runner's excitation-level factor; an unbatched system then gets the scale's batch), and
    ``mean_square_weights`` (n_freq,) asks for :attr:`CoupledResponse.mean_square`
    ``= np.sum(psd * w[:, None], axis=-2)`` (the transfer functions are not scaled). The compiled
    kernel does both while it stores the PSDs (no pass over them afterwards), bit for bit the
    numbers of those numpy expressions, which every other path evaluates.
    """
    per_sample = np.ndim(f_hz) > 1
    if per_sample:
        f = check_sample_grids(f_hz, np.broadcast_shapes(system.carrier.batch_shape,
                                                         *[u.batch_shape for u in system.units]))
    else:
        f = check_frequency_grid(f_hz)
    scale, wts = _scale_and_weights(psd_scale, mean_square_weights, f.shape)
    if any(s.kind == "acoustic" for s in system.excitation.sources):
        return _scaled(_solve_with_acoustic(system, f, keep_transfer=keep_transfer, include_free=include_free,
                                            include_modal=include_modal, check_truncation=check_truncation,
                                            use_compiled=use_compiled, keep_paths=keep_paths), scale, wts)
    if check_truncation:
        _truncation_check(system, float(f.max()))
    omega = 2.0 * np.pi * f
    car = system.carrier
    exc = system.excitation

    idx = [system.unit_dof_indices(u.name) for u in system.units]
    g_res = car.residual_compliance() if system.use_residual else None
    g_res_factor = None  # the damped residual r G_res (CoupledSystem.damped_residual)
    if g_res is not None and system.damped_residual:
        g_res_factor = residual_damping_factor(omega, car.damping_model, car.damping, car.stiffness_damping_beta_s)
    if use_compiled is None:
        use_compiled = HAVE_FUSED
    h_modal = None
    s_in = exc.input_psd(f)  # SI
    structure = _structure(system, include_free, include_modal)
    channels = structure.channels._copy()
    h_unit = None
    residual = _modal_residual(system, g_res, solve_space)
    if residual is not None:
        blocks = [np.asarray(u.apparent_mass_matrix(omega)) for u in system.units]
        h_force, h_accel, a0, h_unit = _numpy_transfer(omega, car, exc, g_res, g_res_factor, blocks, idx,
                                                       residual=residual)
    elif use_compiled and HAVE_FUSED and system.units and _fused_ok(system.units):
        request = None
        lead = np.broadcast_shapes(car.batch_shape, *[u.batch_shape for u in system.units], f.shape[:-1])
        in_kernel = scale is None or scale.shape == lead  # the kernel scales a batch of its own shape only
        if not keep_transfer and (exc.coherence is None or len(exc.sources) == 1):
            request = PsdRequest(s_in, *structure.psd_columns(system, idx, include_modal, include_free),
                                 sample_scale=scale if in_kernel else None, weights=wts if in_kernel else None)
        h_force, h_accel, a0, h_modal, psd, ms = _compiled_transfer(omega, car, exc, g_res, g_res_factor,
                                                                    system.units, idx, request, lead=lead)
        if psd is not None:  # the kernel wrote the PSDs (Eqs. 29-30) into the channel columns
            out = CoupledResponse(f_hz=f, psd=psd, channels=channels, mean_square=ms)
            return out if in_kernel else _scaled(out, scale, wts)
    else:
        blocks = [np.asarray(u.apparent_mass_matrix(omega)) for u in system.units]  # Eq. (16), as in Eq. (17)
        h_force, h_accel, a0, h_unit = _numpy_transfer(omega, car, exc, g_res, g_res_factor, blocks, idx,
                                                       [u.attachment for u in system.units])

    # response PSDs, Eqs. (29)-(30)
    rho = exc.coherence
    # whole-array PSDs of each quantity, then one gather into the channel order
    div_dof, div_modal = _accel_divisors(system)  # g0^2 on translation DOFs, 1 on rotations
    acc_psd = response_psd(h_accel, s_in, rho) / div_dof  # (*b, F, p)
    blocks = [acc_psd, response_psd(h_force, s_in, rho)]
    if include_modal and _modal_units(system.units):
        if h_modal is None:
            h_modal = _modal_transfer(omega, system.units, h_unit)
        blocks.append(response_psd(h_modal, s_in, rho) / div_modal)
    if include_free:
        blocks.append(response_psd(a0, s_in, rho) / div_dof)
    h_ref = None
    if any(u.attachment is not None for u in system.units):
        h_ref = {u.name: hu for u, hu in zip(system.units, h_unit) if u.attachment is not None}
        ref_a, ref_f = _reference_transfer(system.units, idx, h_unit, h_force)
        blocks += [response_psd(ref_a, s_in, rho) / _ref_divisors(system), response_psd(ref_f, s_in, rho)]
    lead = np.broadcast_shapes(*[x.shape[:-2] for x in blocks])
    stacked = np.concatenate([np.broadcast_to(x, lead + x.shape[-2:]) for x in blocks], axis=-1)
    # C order (sample, frequency, channel): reductions then never mix samples
    psd = np.ascontiguousarray(stacked[..., _channel_columns(system, idx, include_modal and bool(system.units),
                                                               include_free)])
    return _scaled(CoupledResponse(
        f_hz=f,
        psd=psd,
        channels=channels,
        h_accel=h_accel if keep_transfer else None,
        h_force=h_force if keep_transfer else None,
        h_free=a0 if keep_transfer else None,
        h_reference=h_ref if keep_transfer else None,
    ), scale, wts)


def _scale_and_weights(psd_scale, weights, grid_shape):
    """``solve``'s ``psd_scale`` and ``mean_square_weights`` as float arrays (None stays None)."""
    scale = None if psd_scale is None else np.asarray(psd_scale, dtype=float)
    if weights is None:
        return scale, None
    w = np.asarray(weights, dtype=float)
    if w.shape != tuple(grid_shape):
        raise InputError(f"solve: mean_square_weights has shape {w.shape}; expected {tuple(grid_shape)}, one weight "
                         "per frequency of the grid")
    return scale, w


def _scaled(resp: CoupledResponse, scale, wts) -> CoupledResponse:
    """``resp`` with ``solve``'s ``psd_scale`` and ``mean_square_weights`` applied by numpy (the
    expressions the compiled kernel reproduces)."""
    if scale is None and wts is None:
        return resp
    psd, paths = resp.psd, resp.path_psd
    if scale is not None:
        try:
            np.broadcast_shapes(scale.shape, psd.shape[:-2])
        except ValueError:
            raise InputError(f"solve: psd_scale has shape {scale.shape}; expected the batch shape "
                             f"{psd.shape[:-2]} of the system (or one that broadcasts with it)") from None
        psd = psd * scale[..., None, None]
        if paths is not None:
            paths = {k: v * scale[..., None, None] for k, v in paths.items()}
    ms = None if wts is None else np.sum(psd * wts[..., :, None], axis=-2)
    return replace(resp, psd=psd, path_psd=paths, mean_square=ms)


def _modal_transfer(omega, units, h_unit):
    """Absolute acceleration of each unit modal mass along its participation direction per
    source, ``T_n (L_n . u) / |L_n|`` (Eq. 2 on the coupled unit-DOF motion u), stacked over the
    units with modes: (*b, n_freq, n_unit_modes, n_src)."""
    parts = []
    for u, hu in zip(units, h_unit):
        if int(u.n_modes) == 0:
            continue
        ln = np.asarray(u.participation)  # (*b, n, d)
        norm = np.sqrt(np.sum(ln**2, axis=-1))  # (*b, n)
        unit_dir = ln / np.where(norm > 0, norm, 1.0)[..., None]  # massless mode: zero direction
        proj = np.einsum("...nd,...fds->...fns", unit_dir, hu)
        t = modal_transmissibility(omega, u.natural_frequency_hz, u.damping_ratio)
        parts.append(t[..., None] * proj)
    lead_m = np.broadcast_shapes(*[x.shape[:-2] for x in parts])
    return np.concatenate([np.broadcast_to(x, lead_m + x.shape[-2:]) for x in parts], axis=-2)


def _reference_transfer(units, idx, h_unit, h_force):
    """Reference-point acceleration q and resultant T^T F of the attached units, stacked:
    two (*b, n_freq, n_ref, n_src) arrays."""
    acc, frc = [], []
    for u, ix, hu in zip(units, idx, h_unit):
        if u.attachment is None:
            continue
        acc.append(hu)
        frc.append(np.einsum("kd,...fks->...fds", np.asarray(u.attachment, dtype=float), h_force[..., ix, :]))
    lead = np.broadcast_shapes(*[x.shape[:-2] for x in acc + frc])
    return tuple(np.concatenate([np.broadcast_to(x, lead + x.shape[-2:]) for x in xs], axis=-2) for xs in (acc, frc))


# --------------------------------------------------------------------------- acoustic source
#: the acoustic path works on blocks of samples whose free-acceleration array stays below this [bytes]
ACOUSTIC_BLOCK_BYTES = 64 * 2**20


def _solve_with_acoustic(system, f, *, keep_transfer, include_free, include_modal, check_truncation,
                         use_compiled, keep_paths):
    from .model import Excitation

    if keep_transfer:
        raise InputError("solve: keep_transfer is not available with an acoustic source (its load is a modal "
                         "cross-spectral matrix, not a source column); use acoustic_psd for the PSDs")
    if check_truncation:
        _truncation_check(system, float(np.max(f)))
    ac = next(s for s in system.excitation.sources if s.kind == "acoustic")
    others = tuple(s for s in system.excitation.sources if s.kind != "acoustic")
    psd_ac = acoustic_psd(system, f, ac, include_free=include_free, include_modal=include_modal)
    paths = {"acoustic": psd_ac}
    total = psd_ac
    channels = build_channels(system, include_free, include_modal)
    if others:
        mech = solve(replace(system, excitation=Excitation(others)), f, include_free=include_free,
                     include_modal=include_modal, check_truncation=False, use_compiled=use_compiled)
        paths["mechanical"] = mech.psd
        lead = np.broadcast_shapes(mech.psd.shape[:-2], psd_ac.shape[:-2])
        total = np.broadcast_to(mech.psd, lead + mech.psd.shape[-2:]) + psd_ac
    return CoupledResponse(f_hz=f, psd=np.ascontiguousarray(total), channels=channels,
                           path_psd=paths if keep_paths else None)


#: eigenvalues of S_Gamma(f) below this fraction of the largest are dropped (their share of any
#: PSD is below n times it)
LOW_RANK_TOLERANCE = 1e-12
#: frequencies per segment of the low-rank factor (each segment keeps its own largest rank)
LOW_RANK_SEGMENT = 25


def _low_rank_segments(csd):
    """S_Gamma(f) = L(f) L(f)^H per frequency, grouped in segments of the grid, each with the
    rank its frequencies need: [(slice, L (F_seg, n, r_seg)), ...]. Real for a real CSD."""
    lam, vec = np.linalg.eigh(csd)  # ascending
    lam = np.where(lam > LOW_RANK_TOLERANCE * lam[:, -1:], lam, 0.0)
    rank = np.count_nonzero(lam, axis=1)
    out = []
    for f0 in range(0, csd.shape[0], LOW_RANK_SEGMENT):
        fs = slice(f0, min(csd.shape[0], f0 + LOW_RANK_SEGMENT))
        r = max(1, int(rank[fs].max()))
        out.append((fs, np.ascontiguousarray(vec[fs, :, -r:] * np.sqrt(lam[fs, None, -r:]))))
    return out


def _hsh(h, csd):
    """diag(H S H^H) real: h (..., F, o, s), csd (..., F, s, s) Hermitian -> (..., F, o)."""
    return np.einsum("...fos,...fst,...fot->...fo", h, csd, h.conj(), optimize=True).real


def acoustic_psd(system: CoupledSystem, f_hz, source=None, *, include_free: bool = True,
                 include_modal: bool = True) -> np.ndarray:
    """Output PSDs (channel order of :func:`build_channels`) under the acoustic source alone.

    Eq. (22) with the force distributed over the surface: the modal forces Gamma_ex,f have the
    cross-spectral matrix S_Gamma(f) (:func:`~impmob_uq.physics.acoustic.modal_force_csd`), so
    the bare-carrier interface acceleration has the cross-spectrum
    ``S_A0 = a0 S_Gamma a0^H`` with ``a0 = -omega^2 Phi_f^T diag(h)`` (the Eq. 22 column per unit
    modal force), and every coupled output ``y = T a0 Gamma`` (Eqs. 25-28 with A0 -> I) has the
    PSD ``diag(T S_A0 T^H)``. The joint acceptances are tabulated once per surface and field
    (cached); per sample the cost is O(F n^2 p).

    ``f_hz``: a common grid (F,), or per-sample frequencies (*b, E) (:func:`check_sample_grids`;
    leading axes broadcasting with the batch of the carrier, the units, the source's sound speed
    and scale; any order within a row): every factor is then evaluated at each sample's own
    points (pressure PSD, J at k = 2 pi f / c, receptances, apparent masses, the damped
    residual), the same numbers as each sample solved alone on its own grid (to the rounding of
    the common grid's low-rank factor of S_Gamma, 1e-12 of its largest eigenvalue).
    """
    if source is None:
        source = next((s for s in system.excitation.sources if s.kind == "acoustic"), None)
        if source is None:
            raise InputError("acoustic_psd: the excitation has no acoustic source")
    car = system.carrier
    surf = car.surface
    if surf is None:
        raise InputError("acoustic_psd: the carrier has no surface data (see docs/acoustic.md)")
    c = None if source.sound_speed_m_s is None else np.asarray(source.sound_speed_m_s, dtype=float)
    scale = np.asarray(source.scale, dtype=float)
    per_sample = np.ndim(f_hz) > 1
    if per_sample:  # one row of frequencies per sample: (*b, E)
        f = check_sample_grids(f_hz, np.broadcast_shapes(car.batch_shape, *[u.batch_shape for u in system.units],
                                                         () if c is None else c.shape, scale.shape))
    else:
        f = check_frequency_grid(f_hz)
    omega = 2.0 * np.pi * f
    idx = [system.unit_dof_indices(u.name) for u in system.units]
    g_res = car.residual_compliance() if system.use_residual else None
    g_res_factor = None
    if g_res is not None and system.damped_residual:
        g_res_factor = residual_damping_factor(omega, car.damping_model, car.damping, car.stiffness_damping_beta_s)
    from .physics.acoustic import acceptance_table

    p_psd = np.asarray(source.psd.asd_at(f), dtype=float)  # Pa^2/Hz, (F,) or (*b, E)
    fld = source.field
    c_min = fld.sound_speed_m_s if c is None else min(fld.sound_speed_m_s, float(np.min(c)))
    k_max = 2 * np.pi * float(np.max(f)) / c_min
    n = car.n_modes
    table = source.acceptance
    if table is None or table.k[-1] < k_max or table.values.shape[1:] != (n, n):
        table = acceptance_table(surf.points_m, surf.area_m2, surf.mode_shapes, fld, k_max, surf.mean_normal)
    weight = fld.psd_factor * p_psd  # (F,) or (*b, E): S_Gamma = weight J (the per-sample scale comes last)
    c0 = None
    if c is None or c.ndim == 0:
        c0 = fld.sound_speed_m_s if c is None else float(c)
    if c0 is not None and not per_sample:
        csd = weight[:, None, None] * table.at(2 * np.pi * f / c0)  # (F, n, n), shared by every sample
        segments = _low_rank_segments(csd)
        dense = None
    else:  # per sample: the spline table at one sound speed (as the common grid), else the dense table
        csd, dense = None, (table if c0 is not None else table.dense())
    lead = np.broadcast_shapes(car.batch_shape, *[u.batch_shape for u in system.units],
                               () if c is None else c.shape, scale.shape, f.shape[:-1])
    S = int(np.prod(lead)) if lead else 1
    p = car.n_dof
    F = f.shape[-1]

    def flat(arr, trailing):
        arr = np.asarray(arr)
        return np.broadcast_to(arr, lead + trailing).reshape((S,) + trailing)

    fn = flat(car.natural_frequency_hz, (n,))
    damp = flat(car.damping, (n,))
    phi = flat(car.mode_shapes, (n, p))
    gres = None if g_res is None else flat(g_res, (p, p))
    grf = None if g_res_factor is None else flat(np.asarray(g_res_factor), (F,))
    c_s = None if dense is None or c0 is not None else flat(c, ())
    om = flat(omega, (F,)) if per_sample else None  # (S, E): each sample's own points
    f_s = flat(f, (F,)) if per_sample else None
    w_s = flat(weight, (F,)) if per_sample else None

    def omega_of(sl):
        """The angular frequencies of a slice of the samples: (F,) common, (B, E) per sample."""
        return omega if om is None else om[sl]

    def block_of(u):
        """Apparent mass of unit u for a slice of the flattened samples: (B or 1, F, d, d)."""
        d = len(u.reference_dofs)
        if isinstance(u, EquipmentUnit) and type(u).apparent_mass_matrix is EquipmentUnit.apparent_mass_matrix:
            arrs = [flat(u.natural_frequency_hz, (u.n_modes,)), flat(u.damping_ratio, (u.n_modes,)),
                    flat(u.participation, (u.n_modes, d)), flat(u.residual_mass, (d, d)),
                    None if u.boundary_stiffness is None else flat(u.boundary_stiffness, (d, d))]
            return lambda sl: apparent_mass(omega_of(sl), *[None if a is None else a[sl] for a in arrs])
        full = np.asarray(u.apparent_mass_matrix(omega))
        if full.ndim == 3 and not per_sample:  # unbatched
            return lambda sl: full[None]
        full = flat(full, (F, d, d))
        return lambda sl: full[sl]

    unit_blocks = [block_of(u) for u in system.units]
    atts = [u.attachment for u in system.units]
    modal_units = [(k, u, flat(u.natural_frequency_hz, (u.n_modes,)), flat(u.damping_ratio, (u.n_modes,)),
                    flat(u.participation, (u.n_modes, len(u.reference_dofs))))
                   for k, u in enumerate(system.units) if int(u.n_modes) > 0]
    real_csd = table.even  # the diffuse J is real; a plane wave's is complex Hermitian
    div_dof, div_modal = _accel_divisors(system)
    n_modal = sum(u.n_modes for _, u, *_ in modal_units) if include_modal else 0
    n_ref = sum(len(u.reference_dofs) for u in system.units if u.attachment is not None)
    n_out = 2 * p + n_modal + (p if include_free else 0) + 2 * n_ref
    div_ref = _ref_divisors(system) if n_ref else None
    out = np.empty((S, F, n_out))
    per_sample_bytes = 16 * F * p * max(n, p) + (0 if dense is None else 8 * F * n * n)
    block = max(1, int(ACOUSTIC_BLOCK_BYTES // per_sample_bytes))
    eye = np.broadcast_to(np.eye(p, dtype=complex), (F, p, p))
    for s0 in range(0, S, block):
        sl = slice(s0, min(S, s0 + block))
        nb = sl.stop - sl.start
        w = omega_of(sl)
        h = modal_receptance(w, fn[sl], damp[sl], car.damping_model)  # (B, F, n)
        acc = interface_accelerance(w, h, phi[sl], None if gres is None else gres[sl],
                                    None if grf is None else grf[sl])
        a0 = -(w**2)[..., None, None] * np.einsum("bni,bfn->bfin", phi[sl], h)  # (B, F, p, n)
        if dense is None:
            # S_A0 = (a0 L)(a0 L)^H with S_Gamma = L L^H of low rank, one BLAS product per
            # frequency over all samples and DOFs: (F_seg, B p, n) @ (F_seg, n, r_seg)
            a0f = np.ascontiguousarray(np.moveaxis(a0, 0, 1)).reshape(F, nb * p, n)
            s_a0 = np.empty((F, nb, p, p), dtype=complex)
            for fs, lf in segments:
                af = a0f[fs]
                yf = (af.real @ lf) + 1j * (af.imag @ lf) if not np.iscomplexobj(lf) else af @ lf
                yf = yf.reshape(yf.shape[0], nb, p, -1)
                s_a0[fs] = np.einsum("fbir,fbjr->fbij", yf, yf.conj(), optimize=True)
            s_a0 = np.moveaxis(s_a0, 0, 1)  # (B, F, p, p) free interface acceleration CSD
        else:
            if per_sample:  # each sample's own k: J at 2 pi f / c (spline at one c, else the dense table)
                k_s = 2 * np.pi * f_s[sl] / (c0 if c0 is not None else c_s[sl, None])
                cs = w_s[sl, :, None, None] * dense.at(k_s)  # (B, E, n, n)
            else:
                cs = weight[None, :, None, None] * dense.at(2 * np.pi * f[None, :] / c_s[sl, None])  # (B, F, n, n)
            if per_sample and c0 is not None:
                # one sound speed: S_Gamma's low-rank factor at each point, as the common grid's (its
                # eigenvalues below LOW_RANK_TOLERANCE of the largest, and the spline's negative ones, dropped)
                a0f = a0.reshape(nb * F, p, n)
                s_a0 = np.empty((nb * F, p, p), dtype=complex)
                for fs, lf in _low_rank_segments(cs.reshape(nb * F, n, n)):
                    af = a0f[fs]
                    yf = (af.real @ lf) + 1j * (af.imag @ lf) if not np.iscomplexobj(lf) else af @ lf
                    s_a0[fs] = np.einsum("fir,fjr->fij", yf, yf.conj(), optimize=True)
                s_a0 = s_a0.reshape(nb, F, p, p)
            else:
                y = (a0.real @ cs) + 1j * (a0.imag @ cs) if real_csd else a0 @ cs
                s_a0 = np.einsum("bfin,bfjn->bfij", y, a0.conj(), optimize=True)  # (B, F, p, p) free accel CSD
        if system.units:
            blocks = [blk(sl) for blk in unit_blocks]
            t_force, t_accel, t_unit = constrained_transfer_functions(blocks, idx, atts, acc,
                                                                      np.broadcast_to(eye, acc.shape))
        else:
            t_force = np.zeros_like(acc)
            t_accel = np.broadcast_to(eye, acc.shape)
            t_unit = []
        parts = [_hsh(t_accel, s_a0) / div_dof, _hsh(t_force, s_a0)]
        if include_modal and modal_units:
            hm = []
            for k, u, ufn, uxi, ul in modal_units:
                norm = np.sqrt(np.sum(ul[sl] ** 2, axis=-1))
                unit_dir = ul[sl] / np.where(norm > 0, norm, 1.0)[..., None]
                proj = np.einsum("...nd,...fds->...fns", unit_dir, t_unit[k])
                hm.append(modal_transmissibility(w, ufn[sl], uxi[sl])[..., None] * proj)
            lead_m = np.broadcast_shapes(*[x.shape[:-2] for x in hm])
            parts.append(_hsh(np.concatenate([np.broadcast_to(x, lead_m + x.shape[-2:]) for x in hm], axis=-2),
                              s_a0) / div_modal)
        if include_free:
            parts.append(np.einsum("...fii->...fi", s_a0).real / div_dof)
        if n_ref:
            ref_a, ref_f = _reference_transfer(system.units, idx, t_unit, t_force)
            parts += [_hsh(ref_a, s_a0) / div_ref, _hsh(ref_f, s_a0)]
        out[sl] = np.concatenate([np.broadcast_to(x, (nb,) + x.shape[-2:]) for x in parts], axis=-1)
    out *= flat(scale, ())[:, None, None]
    cols = _channel_columns(system, idx, include_modal and bool(system.units), include_free)
    psd = np.ascontiguousarray(out[..., cols])
    return psd.reshape(lead + psd.shape[1:]) if lead else psd[0]


# --------------------------------------------------------------------------- adaptive grid
_ADAPTIVE_SLICE = 4096  # samples x frequencies per solve of adaptive_frequency_grid


def adaptive_frequency_grid(system: CoupledSystem, f_min_hz: float, f_max_hz: float, *,
                            tolerance: float | None = None, band_fraction: int = 3, samples: CoupledSystem | None = None,
                            check_samples: CoupledSystem | None = None, **options):
    """Analysis grid placed where the coupled response of ``system`` needs points (issue 15 item 3).

    :func:`~impmob_uq.physics.grid.adaptive_grid` on the PSDs of every output channel of
    ``solve(system, ...)`` and, when given, of every sample of the batched system ``samples``
    (a pilot, e.g. ``impmob_uq.uq.apply.apply_samples(system, bindings, rows)[0]``, so that the
    peaks the samples shift or sharpen are covered too): the fewest points (placed by the peaks
    of the reference response, or log; the edges of the ``1/band_fraction``-octave bands on the
    grid) on which every channel's rms of the nominal and of every sample is within
    ``tolerance`` (relative; default 1e-3) of its value on a fine reference grid. The band mean
    squares' error is estimated (bound only with ``band_tolerance``). The batched system
    ``check_samples`` (other samples) is held out: its rms errors on the chosen grid are reported
    (``check_rms_errors``, an out-of-sample estimate), not bound. ``options`` go to
    ``adaptive_grid`` (``reference_points``, ``max_points``, ``band_floor``, ``band_tolerance``,
    ``placement``, ``base_step``, ``smooth_width``).

    Returns :class:`~impmob_uq.physics.grid.AdaptiveGrid` (``f_hz``, ``rms_error``,
    ``band_error``, ``converged``; per pilot row, the nominal first: ``row_rms_errors``,
    ``row_band_errors``; ``check_rms_errors``).
    """
    from .physics.grid import DEFAULT_TOLERANCE, adaptive_grid
    from .physics.spectral import octave_bands

    tol = DEFAULT_TOLERANCE if tolerance is None else float(tolerance)
    bands = None if band_fraction is None else octave_bands(f_min_hz, f_max_hz, band_fraction)

    def one(s, f):  # in slices of the grid: a batched solve's memory grows with samples x frequencies
        step = max(64, _ADAPTIVE_SLICE // max(1, int(np.prod(s.carrier.natural_frequency_hz.shape[:-1]))))
        return np.concatenate([solve(s, part, include_free=True, include_modal=True, check_truncation=False).psd
                               for part in np.array_split(f, -(-f.size // step))], axis=-2)  # no 1-point slice

    def psd_of(f):
        p = one(system, f)[None]
        return p if samples is None else np.concatenate([p, one(samples, f).reshape((-1,) + p.shape[1:])])

    check_of = None if check_samples is None else (lambda f: one(check_samples, f))
    return adaptive_grid(psd_of, f_min_hz, f_max_hz, tolerance=tol, band_edges_hz=bands, check_of=check_of, **options)
