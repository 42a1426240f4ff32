"""A unit given by its measured apparent mass (issue 11, "Measured apparent mass").

A base-drive test gives the apparent-mass matrix M~(f) of a hard-mounted unit (force at the
interface per interface acceleration, all interface DOFs driven, paper Eq. 14) or, from a
free-unit test, its drive-point accelerance A(f) = M~(f)^-1. :class:`MeasuredUnit` holds M~ on
the measured grid and evaluates it on the study grid, so Eqs. (15)-(17) use it directly
(``Z_e = j omega M~``): no modal model is needed for a nominal run. For sampling in UQ, fit it
(:func:`impmob_uq.equipment.modal_fit.fit_apparent_mass`).

Interpolation onto the study grid: the real and the imaginary part of every entry, each linear
in log f (:func:`interpolate_log_frequency`). Why this and not log-magnitude with unwrapped
phase: it is linear in the data (measurement noise passes through unchanged in size and the
reciprocity M~_ij = M~_ji of a symmetric measurement is kept), it needs no phase unwrapping and
no logarithm of off-diagonal entries that pass through zero, and it is exact at the measured
frequencies. Its error between two points is second order in the spacing: on a resonance of
half-power bandwidth f_n / Q it stays below about (Q df / f_n)^2 of the peak (h^2 / 8 times the
curvature of the resonance), so the test grid must resolve the peaks (df < f_n / (10 Q) keeps it
under 1 %); :attr:`MeasuredUnit.resolution` states what the grid resolves.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from ..errors import InputError, ShapeError

#: frequencies within this relative distance of a band edge count as inside the band
BAND_TOLERANCE = 1e-9
QUANTITIES = ("apparent_mass", "accelerance")


def check_measured_frequencies(name: str, f_hz) -> np.ndarray:
    """A measured frequency axis: 1-D, at least 2 points, finite, > 0, strictly increasing [Hz]."""
    try:
        f = np.array(f_hz, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: {f_hz!r} does not read as frequencies; expected numbers [Hz]") from None
    if f.ndim != 1 or f.size < 2:
        raise ShapeError(f"{name}: shape {f.shape}; expected a 1-D axis of at least 2 frequencies [Hz]")
    bad = ~np.isfinite(f)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise InputError(f"{name}: frequency {i} is missing or not finite ({float(f[i])!r}); expected a frequency "
                         "> 0 Hz at every point")
    if np.any(f <= 0):
        i = int(np.argmax(f <= 0))
        raise InputError(f"{name}: frequency {i} is {float(f[i])!r} Hz; expected frequencies > 0 Hz (a log-frequency "
                         "grid)")
    d = np.diff(f)
    if np.any(d <= 0):
        i = int(np.argmax(d <= 0))
        raise InputError(f"{name}: frequency {i + 1} ({float(f[i + 1])!r} Hz) does not follow frequency {i} "
                         f"({float(f[i])!r} Hz); expected strictly increasing frequencies")
    f.setflags(write=False)
    return f


def interpolate_log_frequency(f_data, values, f_hz, *, what: str = "measured data") -> np.ndarray:
    """``values`` (N, ...) complex on ``f_data`` (N,) evaluated at ``f_hz`` (F,): real and imaginary
    parts linear in log f. Raises :class:`~impmob_uq.errors.InputError` naming both bands when
    ``f_hz`` leaves ``[f_data[0], f_data[-1]]``."""
    f = np.asarray(f_hz, dtype=float)
    lo, hi = float(f_data[0]), float(f_data[-1])
    if f.size and (f.min() < lo * (1 - BAND_TOLERANCE) or f.max() > hi * (1 + BAND_TOLERANCE)):
        raise InputError(
            f"{what}: the analysis grid {f.min():.6g}-{f.max():.6g} Hz leaves the measured band "
            f"{lo:.6g}-{hi:.6g} Hz; expected an analysis band inside the measured one (measured data are "
            "not extrapolated: narrow [frequency] or extend the measurement)")
    x = np.log(f_data)
    xq = np.log(np.clip(f, lo, hi))
    i = np.clip(np.searchsorted(x, xq, side="right") - 1, 0, len(x) - 2)
    t = (xq - x[i]) / (x[i + 1] - x[i])
    t = t.reshape(t.shape + (1,) * (np.ndim(values) - 1))
    v = np.asarray(values)
    return v[i] * (1.0 - t) + v[i + 1] * t


@dataclass(frozen=True)
class FrfMatrix:
    """A measured FRF matrix over named DOFs, as a file gives it.

    Parameters
    ----------
    frequency_hz : (N,) [Hz]
    values : (N, d, d) complex
        Apparent mass [kg, kg m, kg m^2] or accelerance [1/kg ...] (``quantity``), SI; row i,
        column j: response (force) at DOF i per reference (acceleration) at DOF j.
    dofs : tuple of str
        DOF names of the rows and columns (``"z"``, or ``"<node>.<dir>"`` for several nodes).
    quantity : {"apparent_mass", "accelerance"}
    source : str
        Provenance (file name and format).
    notes : tuple of str
        What the reader did beyond reading (dropped a 0 Hz point, filled an entry by reciprocity).
    """

    frequency_hz: np.ndarray
    values: np.ndarray
    dofs: tuple[str, ...]
    quantity: str = "apparent_mass"
    source: str = ""
    notes: tuple[str, ...] = ()

    def __post_init__(self):
        s = object.__setattr__
        where = f"FRF {self.source}" if self.source else "FRF"
        f = check_measured_frequencies(f"{where}.frequency_hz", self.frequency_hz)
        v = np.array(self.values, dtype=complex)
        dofs = (self.dofs,) if isinstance(self.dofs, str) else tuple(str(d) for d in self.dofs)
        d = len(dofs)
        if v.ndim == 1:
            v = v[:, None, None]
        if v.shape != (f.size, d, d):
            raise ShapeError(f"{where}.values: shape {v.shape}; expected ({f.size}, {d}, {d}) for "
                             f"{f.size} frequencies and DOFs {list(dofs)}")
        if len(set(dofs)) != d:
            raise InputError(f"{where}.dofs: {list(dofs)} repeats a DOF; expected distinct DOF names")
        if not np.all(np.isfinite(v)):
            i = int(np.argwhere(~np.isfinite(v))[0][0])
            raise InputError(f"{where}.values: a missing or non-finite value at {f[i]:.6g} Hz; expected finite "
                             "numbers at every frequency")
        if self.quantity not in QUANTITIES:
            raise InputError(f"{where}.quantity: {self.quantity!r}; expected one of {QUANTITIES}")
        v.setflags(write=False)
        s(self, "frequency_hz", f)
        s(self, "values", v)
        s(self, "dofs", dofs)
        s(self, "notes", tuple(self.notes))

    def select(self, dofs: Sequence[str]) -> "FrfMatrix":
        """The sub-matrix over ``dofs`` (the other measured DOFs held fixed: a sub-block of the
        apparent mass; an accelerance is inverted first, :meth:`apparent_mass`)."""
        dofs = tuple(str(d) for d in dofs)
        missing = [d for d in dofs if d not in self.dofs]
        if missing:
            raise InputError(f"FRF {self.source}: DOF(s) {missing} not in the file; its DOFs are {list(self.dofs)}")
        if self.quantity != "apparent_mass":
            return self.apparent_mass().select(dofs)
        ix = [self.dofs.index(d) for d in dofs]
        return FrfMatrix(self.frequency_hz, self.values[:, ix][:, :, ix], dofs, self.quantity, self.source,
                         self.notes)

    def apparent_mass(self) -> "FrfMatrix":
        """The apparent mass: ``values`` itself, or the inverse of an accelerance at every frequency."""
        if self.quantity == "apparent_mass":
            return self
        a = self.values
        cond = np.linalg.cond(a)
        if np.any(~np.isfinite(cond) | (cond > 1e12)):
            i = int(np.argmax(~np.isfinite(cond) | (cond > 1e12)))
            raise InputError(f"FRF {self.source}: the accelerance matrix is singular at {self.frequency_hz[i]:.6g} "
                             f"Hz (condition number {cond[i]:.3g}); expected an invertible drive-point "
                             "accelerance (give the apparent mass instead)")
        eye = np.broadcast_to(np.eye(len(self.dofs), dtype=complex), a.shape)
        return FrfMatrix(self.frequency_hz, np.linalg.solve(a, eye), self.dofs, "apparent_mass", self.source,
                         self.notes + ("accelerance inverted into the apparent mass",))


@dataclass(frozen=True)
class MeasuredUnit:
    """Equipment unit given by its measured apparent-mass matrix (the unit protocol of
    :mod:`impmob_uq.model`, used directly in Eqs. 15-17).

    Parameters
    ----------
    name : str
    interface_dofs : sequence of str
        Carrier DOF labels the unit attaches to (k of them).
    frequency_hz : (N,) [Hz]
        The measured grid (strictly increasing, > 0).
    apparent_mass : (N, d, d) complex [kg, kg m, kg m^2]
        M~ on the measured grid, over ``reference_dofs`` when ``attachment`` is given, else over
        ``interface_dofs`` (d = k).
    total_mass_kg : float, optional [kg]
    attachment : (k, d) array, optional
        Rigid-body transformation from the unit's reference DOFs to its feet (a unit on several
        rigidly tied feet measured about its reference point).
    reference_dofs : sequence of str, optional
        Names of the d DOFs of ``apparent_mass`` (default: ``interface_dofs``).
    source : str
        Provenance (file and format, "synthetic ...").
    """

    name: str
    interface_dofs: tuple[str, ...]
    frequency_hz: np.ndarray
    apparent_mass: np.ndarray
    total_mass_kg: float | None = None
    attachment: np.ndarray | None = None
    reference_dofs: tuple[str, ...] | None = None
    source: str = ""

    def __post_init__(self):
        s = object.__setattr__
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"unit.name: {self.name!r}; expected a non-empty string")
        nm = f"unit {self.name!r}"
        dofs = (self.interface_dofs,) if isinstance(self.interface_dofs, str) else tuple(self.interface_dofs)
        if not dofs or len(set(dofs)) != len(dofs):
            raise InputError(f"{nm}.interface_dofs: {dofs!r}; expected distinct carrier DOF labels")
        f = check_measured_frequencies(f"{nm}.frequency_hz", self.frequency_hz)
        m = np.array(self.apparent_mass, dtype=complex)
        if m.ndim == 1:
            m = m[:, None, None]
        if self.attachment is None:
            ref = dofs if self.reference_dofs is None else tuple(self.reference_dofs)
            if ref != dofs:
                raise InputError(f"{nm}.reference_dofs: {ref!r} without an attachment; expected the interface "
                                 f"DOFs {dofs!r} (or give attachment)")
        else:
            t = np.array(self.attachment, dtype=float)
            if t.ndim != 2 or t.shape[0] != len(dofs) or not np.all(np.isfinite(t)):
                raise ShapeError(f"{nm}.attachment: shape {t.shape}; expected finite ({len(dofs)}, d) for "
                                 f"{len(dofs)} interface DOFs")
            t.setflags(write=False)
            s(self, "attachment", t)
            ref = (tuple(f"{self.name}.ref{i + 1}" for i in range(t.shape[1])) if self.reference_dofs is None
                   else tuple(self.reference_dofs))
            if len(ref) != t.shape[1]:
                raise ShapeError(f"{nm}.reference_dofs: {len(ref)} names for an attachment of {t.shape[1]} columns")
        d = len(ref)
        if m.shape != (f.size, d, d):
            raise ShapeError(f"{nm}.apparent_mass: shape {m.shape}; expected ({f.size}, {d}, {d}) for {f.size} "
                             f"measured frequencies and DOFs {list(ref)}")
        if not np.all(np.isfinite(m)):
            i = int(np.argwhere(~np.isfinite(m))[0][0])
            raise InputError(f"{nm}.apparent_mass: a non-finite value at {f[i]:.6g} Hz; expected finite numbers")
        m.setflags(write=False)
        s(self, "interface_dofs", dofs)
        s(self, "reference_dofs", ref)
        s(self, "frequency_hz", f)
        s(self, "apparent_mass", m)
        if self.total_mass_kg is not None:
            tm = float(self.total_mass_kg)
            if not np.isfinite(tm) or tm <= 0:
                raise InputError(f"{nm}.total_mass_kg: {self.total_mass_kg!r}; expected a finite mass > 0 kg")
            s(self, "total_mass_kg", tm)
        s(self, "source", str(self.source))

    @classmethod
    def from_frf(cls, name: str, frf: FrfMatrix, interface_dofs: Sequence[str], *,
                 file_dofs: Sequence[str] | None = None, total_mass_kg: float | None = None,
                 attachment=None, reference_dofs=None) -> "MeasuredUnit":
        """The unit from a file's FRF matrix: ``file_dofs`` (default: all of the file's, in its
        order) are the file DOFs that map, in order, onto ``interface_dofs`` (or onto
        ``reference_dofs`` with an ``attachment``); an accelerance is inverted first."""
        chosen = tuple(frf.dofs if file_dofs is None else file_dofs)
        targets = tuple(interface_dofs) if attachment is None else (
            tuple(reference_dofs) if reference_dofs is not None else None)
        if targets is not None and len(targets) != len(chosen):
            raise InputError(f"unit {name!r}: the file {frf.source} gives DOFs {list(chosen)} and the unit has "
                             f"{list(targets)}; expected one file DOF per unit DOF")
        sub = frf.select(chosen)
        src = frf.source + ("; " + "; ".join(sub.notes) if sub.notes else "")
        return cls(name=name, interface_dofs=tuple(interface_dofs), frequency_hz=sub.frequency_hz,
                   apparent_mass=sub.values, total_mass_kg=total_mass_kg, attachment=attachment,
                   reference_dofs=reference_dofs, source=src)

    # ------------------------------------------------------------------ the unit protocol
    @property
    def n_modes(self) -> int:
        return 0

    @property
    def mode_labels(self) -> tuple[str, ...]:
        return ()

    @property
    def n_dof(self) -> int:
        return len(self.interface_dofs)

    @property
    def batch_shape(self) -> tuple[int, ...]:
        return ()

    @property
    def band_hz(self) -> tuple[float, float]:
        """The measured band [Hz]."""
        return float(self.frequency_hz[0]), float(self.frequency_hz[-1])

    @property
    def resolution(self) -> float:
        """Largest relative step df / f of the measured grid [-]: a peak of quality factor Q is
        interpolated within about 1 % when Q times this stays below 0.1 (module docstring)."""
        f = self.frequency_hz
        return float(np.max(np.diff(f) / f[:-1]))

    def apparent_mass_matrix(self, omega) -> np.ndarray:
        """M~ at ``omega`` [rad/s], shape (F, d, d) complex [kg]: real and imaginary parts linear in
        log f between the measured points; an :class:`~impmob_uq.errors.InputError` naming both
        bands when the grid leaves the measured band."""
        f = np.asarray(omega, dtype=float) / (2.0 * np.pi)
        return interpolate_log_frequency(self.frequency_hz, self.apparent_mass, f,
                                         what=f"unit {self.name!r} (measured apparent mass, {self.source})")

    @property
    def static_mass(self) -> np.ndarray:
        """Real part of M~ at the lowest measured frequency [kg], (d, d): the rigid mass when the
        measurement starts well below the first resonance."""
        return self.apparent_mass[0].real.copy()
