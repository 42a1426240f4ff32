"""Modal fit of a measured apparent mass: poles and effective masses (issue 11).

The model is the paper's Eq. (16) on the measured DOFs,

    M~(omega) = m_B + sum_n L_n^T L_n T_n(omega),
    T_n = (omega_n^2 + 2 j xi_n omega_n omega) / (omega_n^2 - omega^2 + 2 j xi_n omega_n omega),

so the fitted unit is an :class:`~impmob_uq.model.EquipmentUnit` that UQ samples like any modal
unit (frequencies, Q, effective masses; the residual takes up mass changes).

Procedure (:func:`fit_apparent_mass`):

1. peak picking: the peaks of sum_i |M~_ii(f)| / median_f |M~_ii| (each DOF on its own scale, so
   a mode seen in a rotation in kg m^2 counts as one seen in kg; prominence in decades), the
   damping from the half-power width of each peak;
2. variable projection: for given poles (omega_n, xi_n) the model is linear in the symmetric
   matrices A_n = L_n^T L_n and m_B, which a linear least-squares solve gives; the poles are
   refined by :func:`scipy.optimize.least_squares` on that projected residual;
3. each A_n is replaced by its best rank-one part L_n^T L_n (leading eigenpair) and, for more
   than one DOF, all of (omega_n, xi_n, L_n, m_B) are refined together; m_B is finally made
   positive semi-definite (a negative eigenvalue is clipped, and the note says by how much).

Residuals are relative: each frequency's misfit is divided by the Frobenius norm of the
measured matrix there, the maximum-likelihood weighting for noise proportional to the signal
(a test's usual error), which weighs a peak and an anti-resonance alike.

The quality of fit (:func:`fit_quality`) is the rms relative error per DOF (diagonal entry, and
the whole matrix as ``"all"``) and per third-octave band (base-10 bands, centres 10^(k/10) Hz).
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Sequence

import numpy as np

from ..errors import InputError
from ..model import EquipmentUnit
from .measured import MeasuredUnit, check_measured_frequencies

#: damping ratio bounds of the fit [-] and the guess when a peak's half-power width is unclear
XI_BOUNDS = (1e-4, 0.5)
XI_GUESS = 0.02
#: a peak must stand this many decades above its surroundings to count as a mode (automatic count)
MIN_PROMINENCE_DECADES = 0.05


@dataclass(frozen=True)
class ModalFit:
    """Result of :func:`fit_apparent_mass`.

    Attributes
    ----------
    unit : EquipmentUnit
        The fitted modal unit (sampleable in UQ).
    quality : pandas.DataFrame
        Columns ``dof`` (a DOF name or ``"all"``), ``band_center_hz``, ``band_low_hz``,
        ``band_high_hz``, ``n_points``, ``rms_relative_error`` [-] (:func:`fit_quality`).
    rms_relative_error : dict
        Over the whole band, per DOF name and ``"all"`` [-].
    notes : tuple of str
    """

    unit: EquipmentUnit
    quality: object
    rms_relative_error: dict
    notes: tuple[str, ...] = ()

    def worst_band(self, dof: str = "all"):
        """The row of ``quality`` with the largest error for ``dof``."""
        q = self.quality[self.quality["dof"] == dof]
        return q.loc[q["rms_relative_error"].idxmax()]


def model_apparent_mass(omega, fn_hz, xi, participation, residual_mass) -> np.ndarray:
    """Eq. (16): (F, d, d) complex from (n,), (n,), (n, d), (d, d)."""
    from ..physics.impedance import apparent_mass

    return apparent_mass(np.asarray(omega, dtype=float), fn_hz, xi, participation, residual_mass)


def _transmissibility(omega, wn, xi):
    num = wn[None, :] ** 2 + 2j * xi[None, :] * wn[None, :] * omega[:, None]
    return num / (num - omega[:, None] ** 2)  # (F, n)


def _peaks(f, m, n_modes, where):
    from scipy.signal import find_peaks, peak_prominences

    diag = np.abs(np.einsum("fii->fi", m))  # each DOF scaled by its median: kg and kg m^2 alike
    ind = np.sum(diag / np.maximum(np.median(diag, axis=0), 1e-300), axis=1)
    ind = np.maximum(ind, np.max(ind) * 1e-300)
    lg = np.log10(ind)
    pk, _ = find_peaks(lg)
    if pk.size:
        prom = peak_prominences(lg, pk)[0]
    else:
        prom = np.zeros(0)
    order = np.argsort(prom)[::-1]
    if n_modes is None:
        chosen = pk[order][prom[order] >= MIN_PROMINENCE_DECADES]
    else:
        if pk.size < n_modes:
            raise InputError(f"{where}: {n_modes} modes asked for but only {pk.size} peak(s) in the measured "
                             "apparent mass; expected at least one peak per mode (lower fit n_modes)")
        chosen = pk[order][:n_modes]
    chosen = np.sort(chosen)
    if chosen.size == 0:
        raise InputError(f"{where}: no resonance peak in the measured apparent mass (none stands "
                         f"{MIN_PROMINENCE_DECADES} decades above its surroundings); give n_modes, or use the "
                         "measured unit without a fit")
    fn, xi = f[chosen], []
    for p in chosen:
        half = ind[p] / np.sqrt(2.0)
        lo = p
        while lo > 0 and ind[lo] > half:
            lo -= 1
        hi = p
        while hi < len(f) - 1 and ind[hi] > half:
            hi += 1
        z = (f[hi] - f[lo]) / (2.0 * f[p]) if 0 < lo and hi < len(f) - 1 else XI_GUESS
        xi.append(float(np.clip(z, 2 * XI_BOUNDS[0], 0.3)))
    return fn, np.array(xi)


def _sym_pairs(d):
    return [(i, j) for i in range(d) for j in range(i, d)]


def _projected(theta, omega, y_re, y_im, w, n):
    """Linear least squares of the symmetric entries for the poles ``theta`` (log fn, log xi)."""
    wn = 2 * np.pi * np.exp(theta[:n])
    xi = np.exp(theta[n:])
    t = _transmissibility(omega, wn, xi)  # (F, n)
    basis_re = np.column_stack([t.real, np.ones(len(omega))]) * w[:, None]
    basis_im = np.column_stack([t.imag, np.zeros(len(omega))]) * w[:, None]
    b = np.vstack([basis_re, basis_im])  # (2F, n + 1)
    y = np.vstack([y_re, y_im])  # (2F, P)
    c, *_ = np.linalg.lstsq(b, y, rcond=None)
    return c, (b @ c - y)


def fit_apparent_mass(frequency_hz, apparent_mass, dofs: Sequence[str], *, name: str = "unit",
                      n_modes: int | None = None, band_hz: tuple[float, float] | None = None,
                      total_mass_kg: float | None = None, **unit_fields) -> ModalFit:
    """Fit Eq. (16) to a measured apparent mass (module docstring for the method).

    Parameters
    ----------
    frequency_hz : (N,) [Hz]
    apparent_mass : (N, d, d) complex [kg]
    dofs : sequence of str
        The unit's interface DOF labels (d of them), for the fitted :class:`EquipmentUnit`.
    name : str
    n_modes : int, optional
        Number of modes; default: every peak standing ``MIN_PROMINENCE_DECADES`` above its
        surroundings.
    band_hz : (f_low, f_high), optional
        Fit only the measured points in this band (default: all).
    total_mass_kg : float, optional
        Passed on to the unit (reporting).
    **unit_fields
        Further :class:`EquipmentUnit` fields (e.g. an attachment), passed on unchanged.
    """
    from scipy.optimize import least_squares

    where = f"unit {name!r} modal fit"
    f = check_measured_frequencies(f"{where}.frequency_hz", frequency_hz)
    m = np.array(apparent_mass, dtype=complex)
    if m.ndim == 1:
        m = m[:, None, None]
    dofs = tuple(dofs)
    d = len(dofs)
    if m.shape != (f.size, d, d):
        raise InputError(f"{where}: apparent mass of shape {m.shape}; expected ({f.size}, {d}, {d})")
    if band_hz is not None:
        keep = (f >= band_hz[0]) & (f <= band_hz[1])
        if keep.sum() < 4:
            raise InputError(f"{where}: band {band_hz} Hz holds {int(keep.sum())} measured points; expected at least 4")
        f, m = f[keep], m[keep]
    if n_modes is not None and (int(n_modes) != n_modes or n_modes < 1):
        raise InputError(f"{where}: n_modes {n_modes!r}; expected an integer >= 1")
    notes = []
    omega = 2 * np.pi * f
    fn0, xi0 = _peaks(f, m, n_modes, where)
    n = fn0.size
    pairs = _sym_pairs(d)
    ms = 0.5 * (m + np.swapaxes(m, 1, 2))
    w = 1.0 / np.maximum(np.linalg.norm(ms, axis=(1, 2)), 1e-300)
    y = np.stack([ms[:, i, j] for i, j in pairs], axis=1) * w[:, None]  # (F, P)
    y_re, y_im = y.real, y.imag
    lo = np.concatenate([np.full(n, np.log(f[0])), np.full(n, np.log(XI_BOUNDS[0]))])
    hi = np.concatenate([np.full(n, np.log(f[-1])), np.full(n, np.log(XI_BOUNDS[1]))])
    theta0 = np.clip(np.concatenate([np.log(fn0), np.log(xi0)]), lo + 1e-12, hi - 1e-12)
    sol = least_squares(lambda th: _projected(th, omega, y_re, y_im, w, n)[1].ravel(), theta0,
                        bounds=(lo, hi), x_scale=1.0, xtol=1e-12, ftol=1e-12, gtol=1e-12, max_nfev=200 * (2 * n + 1))
    theta = sol.x
    c, _ = _projected(theta, omega, y_re, y_im, w, n)  # (n + 1, P)
    a = np.zeros((n + 1, d, d))
    for p, (i, j) in enumerate(pairs):
        a[:, i, j] = a[:, j, i] = c[:, p]
    fn, xi = np.exp(theta[:n]), np.exp(theta[n:])
    lam, vec = np.linalg.eigh(a[:n])  # ascending
    keep = lam[:, -1] > 0
    if not np.all(keep):
        notes.append(f"dropped {int((~keep).sum())} fitted pole(s) with no positive effective mass at "
                     f"{', '.join(f'{x:.4g}' for x in fn[~keep])} Hz")
    fn, xi, lam, vec = fn[keep], xi[keep], lam[keep], vec[keep]
    if fn.size == 0:
        raise InputError(f"{where}: no fitted mode has a positive effective mass; expected a measured apparent "
                         "mass with resonances (use the measured unit without a fit)")
    ln = np.sqrt(lam[:, -1])[:, None] * vec[:, :, -1]  # (n, d) leading rank-one part
    mb = a[n]
    if d > 1:
        fn, xi, ln, mb = _refine(omega, ms, w, fn, xi, ln, mb, f)
    mb = 0.5 * (mb + mb.T)
    ev, evec = np.linalg.eigh(mb)
    if ev.min() < 0:
        notes.append(f"residual mass made positive semi-definite (smallest eigenvalue {ev.min():.4g} clipped to 0)")
        mb = (evec * np.maximum(ev, 0.0)) @ evec.T
    order = np.argsort(fn)
    allowed = {fl.name for fl in fields(EquipmentUnit)}
    extra = {k: v for k, v in unit_fields.items() if k in allowed}
    unknown = sorted(set(unit_fields) - allowed)
    if unknown:
        raise InputError(f"{where}: unknown EquipmentUnit field(s) {unknown}")
    unit = EquipmentUnit(name=name, interface_dofs=dofs, natural_frequency_hz=fn[order], damping_ratio=xi[order],
                         participation=ln[order], residual_mass=mb, total_mass_kg=total_mass_kg, **extra)
    model = model_apparent_mass(omega, unit.natural_frequency_hz, unit.damping_ratio, unit.participation,
                                unit.residual_mass)
    quality = fit_quality(f, m, model, dofs)
    overall = {}
    for k, dof in enumerate(dofs):
        overall[dof] = _rel(m[:, k, k], model[:, k, k])
    overall["all"] = _rel(m, model)
    return ModalFit(unit=unit, quality=quality, rms_relative_error=overall, notes=tuple(notes))


def fit_measured_unit(unit: MeasuredUnit, *, n_modes: int | None = None,
                      band_hz: tuple[float, float] | None = None) -> ModalFit:
    """:func:`fit_apparent_mass` of a :class:`MeasuredUnit` (its DOFs, mass and attachment)."""
    from dataclasses import replace

    fit = fit_apparent_mass(unit.frequency_hz, unit.apparent_mass, unit.reference_dofs, name=unit.name,
                            n_modes=n_modes, band_hz=band_hz, total_mass_kg=unit.total_mass_kg)
    if unit.attachment is None:
        return fit
    names = {fl.name for fl in fields(EquipmentUnit)}
    if "attachment" not in names:
        raise InputError(f"unit {unit.name!r}: a fit of a unit on several feet needs EquipmentUnit.attachment")
    extra = {"attachment": unit.attachment}
    if "reference_dofs" in names:
        extra["reference_dofs"] = unit.reference_dofs
    return replace(fit, unit=replace(fit.unit, interface_dofs=unit.interface_dofs, **extra))


def _refine(omega, ms, w, fn, xi, ln, mb, f):
    from scipy.optimize import least_squares

    n, d = ln.shape
    iu = np.triu_indices(d)

    def unpack(x):
        th_f, th_x = x[:n], x[n:2 * n]
        L = x[2 * n:2 * n + n * d].reshape(n, d)
        b = np.zeros((d, d))
        b[iu] = x[2 * n + n * d:]
        b = b + np.triu(b, 1).T
        return np.exp(th_f), np.exp(th_x), L, b

    def resid(x):
        a, b, L, mbx = unpack(x)
        t = _transmissibility(omega, 2 * np.pi * a, b)
        mod = np.einsum("fn,ni,nj->fij", t, L, L) + mbx[None]
        r = (mod - ms)[:, iu[0], iu[1]] * w[:, None]
        return np.concatenate([r.real.ravel(), r.imag.ravel()])

    x0 = np.concatenate([np.log(fn), np.log(xi), ln.ravel(), mb[iu]])
    lo = np.full(x0.size, -np.inf)
    hi = np.full(x0.size, np.inf)
    lo[:n], hi[:n] = np.log(f[0]), np.log(f[-1])
    lo[n:2 * n], hi[n:2 * n] = np.log(XI_BOUNDS[0]), np.log(XI_BOUNDS[1])
    x0 = np.clip(x0, lo + 1e-12, hi - 1e-12)
    sol = least_squares(resid, x0, bounds=(lo, hi), x_scale="jac", xtol=1e-12, ftol=1e-12, gtol=1e-12,
                        max_nfev=100 * x0.size)
    return unpack(sol.x)


def _rel(meas, model) -> float:
    den = np.sum(np.abs(meas) ** 2)
    return float(np.sqrt(np.sum(np.abs(model - meas) ** 2) / den)) if den > 0 else float("nan")


def third_octave_bands(f_lo: float, f_hi: float) -> np.ndarray:
    """Base-10 third-octave bands covering [f_lo, f_hi]: rows (low, centre, high) [Hz]."""
    k = np.arange(int(np.round(10 * np.log10(f_lo))), int(np.round(10 * np.log10(f_hi))) + 1)
    c = 10.0 ** (k / 10)
    return np.column_stack([c * 10 ** -0.05, c, c * 10 ** 0.05])


def fit_quality(frequency_hz, measured, model, dofs: Sequence[str]):
    """rms relative error of ``model`` against ``measured`` (both (N, d, d)) per DOF (the diagonal
    entry; ``"all"``: the whole matrix) and per third-octave band, as a DataFrame (bands with no
    measured point are left out): sqrt(sum |model - measured|^2 / sum |measured|^2) over the band."""
    import pandas as pd

    f = np.asarray(frequency_hz, dtype=float)
    rows = []
    for lo, c, hi in third_octave_bands(f[0], f[-1]):
        sel = (f >= lo) & (f < hi)
        if not np.any(sel):
            continue
        for k, dof in enumerate(dofs):
            rows.append((dof, c, lo, hi, int(sel.sum()), _rel(measured[sel, k, k], model[sel, k, k])))
        rows.append(("all", c, lo, hi, int(sel.sum()), _rel(measured[sel], model[sel])))
    return pd.DataFrame(rows, columns=["dof", "band_center_hz", "band_low_hz", "band_high_hz", "n_points",
                                       "rms_relative_error"])
