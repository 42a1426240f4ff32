"""Spectral arithmetic: rms, band mean squares, octave bands and Miles' equation, one home each.

Which integration rule for which quantity (the same quantity uses the same rule everywhere):

* **Computed spectra on the analysis grid** -- response PSDs of :func:`impmob_uq.solver.solve`,
  Monte Carlo sample PSDs and their statistics (P95/50 PSD, MPE), notched inputs -- are
  integrated by the **trapezoid rule on the grid**: :func:`mean_square`, :func:`rms`,
  :func:`band_mean_square`. A band edge that falls between two grid points is placed by linear
  interpolation of the cumulative trapezoid integral (exact at grid points, within the
  trapezoid rule's own error inside an interval). :func:`trapezoid_weights` and
  :func:`band_weights` are the same rules written as weight vectors (``psd @ w``), for reductions
  that are one product per sample (the runner).
* **The peak-corrected trapezoid rule** (``quadrature="peak"`` of :func:`mean_square`, :func:`rms`,
  :func:`band_mean_square`; :func:`peak_corrections`), for a study's ``[frequency] quadrature =
  "peak"``: the trapezoid rule plus, at each undersampled resonance peak, the exact integral of a
  fitted single-mode model minus the trapezoid sum of that model (resonance subtraction). A
  study with it uses it for the rms of the nominal and of every sample (the runner), the Sobol'
  band mean squares and the sizing of an adaptive grid; level and envelope arithmetic (ratios of
  spectra on the same grid, the P95/50 PSD and its rms, notching, margins), the load paths'
  shares and the plots keep the trapezoid rule. The default is the trapezoid rule.
* **Breakpoint specs** (straight lines on log-log axes, NASA-HDBK-7005 Sec. 5) are integrated
  **exactly** as power laws; that integral lives with the specs,
  :meth:`impmob_uq.levels.spec.BreakpointSpec.mean_square` and
  :meth:`~impmob_uq.levels.spec.BreakpointSpec.band_mean_square`.

The two rules differ only where a computed PSD is coarsely sampled on log-log slopes; on the
studies' grids they agree to better than 1e-3 in mean square.

Nomenclature: ``f_hz`` frequency [Hz]; ``psd`` one-sided spectral density [unit^2/Hz] (g^2/Hz,
N^2/Hz, (rad/s^2)^2/Hz, ...); ``edges_hz`` band edges ``(lower, upper)`` [Hz]; ``q`` amplification
factor ``Q = 1 / (2 zeta)`` [-].
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.physics.peak_pair import PAIR_GAP, fit_pair
from impmob_uq.physics.peak_pair import PROMINENCE as PAIR_PROMINENCE

try:
    from impmob_uq.physics import peak_fused as _peak_fused
except ImportError:  # numba not installed: the numpy twin
    _peak_fused = None

#: the compiled twin of :func:`peak_corrections` is used by default (numba installed and the
#: environment variable ``IMPMOB_UQ_NUMBA`` not ``"0"``, as for the solver's fused kernel)
HAVE_PEAK_FUSED = _peak_fused is not None and os.environ.get("IMPMOB_UQ_NUMBA", "1") != "0"

__all__ = [
    "trapezoid_weights",
    "band_weights",
    "QUADRATURES",
    "mean_square",
    "rms",
    "band_mean_square",
    "peak_corrections",
    "OctaveBands",
    "octave_bands",
    "OCTAVE_RATIO_BASE10",
    "miles_grms",
    "miles_grms_exact",
]


# --------------------------------------------------------------------------------------------
# grids
# --------------------------------------------------------------------------------------------
def _grid(f_hz, name="f_hz"):
    f = np.asarray(f_hz, dtype=float)
    if f.ndim != 1:
        raise ShapeError(f"{name}: shape {f.shape}; expected a 1-D frequency grid [Hz]")
    if f.size < 2:
        raise InputError(f"{name}: {f.size} frequencies; expected at least 2")
    if not np.all(np.isfinite(f)) or np.any(f < 0) or np.any(np.diff(f) <= 0):
        raise InputError(f"{name}: {f}; expected finite, non-negative, strictly increasing [Hz]")
    return f


def _edges(edges_hz):
    raw = getattr(edges_hz, "edges_hz", edges_hz)  # OctaveBands or an (n_bands, 2) array
    e = np.asarray(raw, dtype=float)
    if e.ndim == 1 and e.size == 2:
        e = e[None, :]
    if e.ndim != 2 or e.shape[1] != 2:
        raise ShapeError(f"edges_hz: shape {e.shape}; expected (n_bands, 2) of (lower_hz, upper_hz)")
    if not np.all(np.isfinite(e)) or np.any(e[:, 1] < e[:, 0]):
        raise InputError(f"edges_hz: {e.tolist()}; expected finite bands with upper_hz >= lower_hz [Hz]")
    return e


def trapezoid_weights(f_hz):
    """Trapezoid-rule weights of a grid: ``mean square = psd @ w``.

    Parameters
    ----------
    f_hz : array_like, shape (n_f,)
        Strictly increasing frequencies [Hz].

    Returns
    -------
    ndarray, shape (n_f,)
        ``w_0 = df_0 / 2``, ``w_k = (df_{k-1} + df_k) / 2``, ``w_{n-1} = df_{n-2} / 2`` [Hz].
    """
    f = _grid(f_hz)
    half = 0.5 * np.diff(f)
    w = np.zeros(f.size)
    w[:-1] += half
    w[1:] += half
    return w


def band_weights(f_hz, edges_hz):
    """Weights of the trapezoid band mean squares: ``band mean square = psd @ w.T``.

    The cumulative trapezoid integral of the PSD is interpolated linearly (in grid index) at
    each band edge, the edges being clipped to the grid; a band's mean square is the difference
    at its two edges. A band outside the grid gets zero weight. For bands that meet on the grid,
    the weights of adjacent bands add up to the trapezoid weights of their span.

    Parameters
    ----------
    f_hz : array_like, shape (n_f,)
        Strictly increasing frequencies [Hz].
    edges_hz : array_like, shape (n_bands, 2), or OctaveBands
        Band edges ``(lower_hz, upper_hz)`` [Hz].

    Returns
    -------
    ndarray, shape (n_bands, n_f)
        [Hz].
    """
    f = _grid(f_hz)
    e = _edges(edges_hz)
    n = f.size
    half = 0.5 * np.diff(f)
    full = trapezoid_weights(f)  # cumulative weights of the points strictly before the index
    last = np.concatenate([[0.0], half])  # weight of the point at the index itself
    j = np.arange(n)[None, :]

    def cumulative(edge):
        # C[i, j] = weight of point j in the trapezoid integral from f[0] to f[i], taken at the
        # two grid indices around each edge and blended linearly
        x = np.interp(np.clip(edge, f[0], f[-1]), f, np.arange(n, dtype=float))
        i = np.clip(np.floor(x).astype(int), 0, n - 2)
        t = (x - i)[:, None]
        i = i[:, None]

        def column(k):
            return np.where(j < k, full[None, :], np.where(j == k, last[None, :], 0.0))

        return column(i) * (1 - t) + column(i + 1) * t

    return cumulative(e[:, 1]) - cumulative(e[:, 0])


# --------------------------------------------------------------------------------------------
# reductions of computed spectra (trapezoid rule on the grid)
# --------------------------------------------------------------------------------------------
def _check_axis(f, p, axis, name="psd"):
    if p.ndim < 1 or not -p.ndim <= axis < p.ndim or p.shape[axis] != f.size:
        raise ShapeError(f"{name}: shape {p.shape}; expected len(f_hz) = {f.size} along axis {axis}")


def _quadrature(quadrature):
    if quadrature not in QUADRATURES:
        raise InputError(f"quadrature: {quadrature!r}; expected one of {list(QUADRATURES)}")
    return quadrature


def mean_square(f_hz, psd, axis=-1, quadrature="trapezoid"):
    """Mean square of spectral densities on their grid [unit^2].

    Parameters
    ----------
    f_hz : array_like, shape (n_f,)
        Strictly increasing frequencies [Hz].
    psd : array_like
        Spectral densities with the frequency on ``axis`` [unit^2/Hz].
    axis : int
        Frequency axis of ``psd``.
    quadrature : {"trapezoid", "peak"}
        The trapezoid rule, or the peak-corrected trapezoid rule (:func:`peak_corrections`).

    Returns
    -------
    ndarray
        ``psd`` with ``axis`` integrated out [unit^2].
    """
    f = _grid(f_hz)
    p = np.asarray(psd, dtype=float)
    _check_axis(f, p, axis)
    out = np.trapezoid(p, f, axis=axis)
    if _quadrature(quadrature) == "peak":
        out = corrected_mean_square(out, peak_corrections(f, p, axis=axis)[0])
    return out


def corrected_mean_square(trapezoid_ms, correction):
    """The peak-corrected mean squares ``trapezoid_ms + correction`` [unit^2], element by element;
    where that sum is not positive the peak models misfit (the mean square of a PSD cannot be
    negative, nor zero with a peak in it) and the trapezoid value is kept."""
    t = np.asarray(trapezoid_ms, dtype=float)
    c = t + np.asarray(correction, dtype=float)
    return np.where(c > 0.0, c, t)


def rms(f_hz, psd, axis=-1, quadrature="trapezoid"):
    """Root mean square of spectral densities on their grid [unit].

    ``sqrt(mean_square(f_hz, psd, axis, quadrature))``; same parameters as :func:`mean_square`.
    """
    return np.sqrt(mean_square(f_hz, psd, axis=axis, quadrature=quadrature))


def band_mean_square(f_hz, psd, edges_hz, axis=-1, quadrature="trapezoid"):
    """Band mean squares of spectral densities on their grid [unit^2].

    Parameters
    ----------
    f_hz : array_like, shape (n_f,)
        Strictly increasing frequencies [Hz].
    psd : array_like
        Spectral densities with the frequency on ``axis`` [unit^2/Hz].
    edges_hz : array_like, shape (n_bands, 2), or OctaveBands
        Band edges [Hz], clipped to the grid (see :func:`band_weights`).
    axis : int
        Frequency axis of ``psd``.
    quadrature : {"trapezoid", "peak"}
        The trapezoid rule, or the peak-corrected trapezoid rule (:func:`peak_corrections`).

    Returns
    -------
    ndarray
        ``psd`` with ``axis`` replaced by the band axis (n_bands) [unit^2].

    Notes
    -----
    Each band is a sum over the grid points it touches, along ``axis`` and with no BLAS, so a
    sample's numbers never depend on the other samples of its batch.
    """
    f = _grid(f_hz)
    p = np.asarray(psd, dtype=float)
    _check_axis(f, p, axis)
    w = band_weights(f, edges_hz)
    axis = axis % p.ndim
    shape = [1] * p.ndim
    shape[axis] = -1
    out_shape = list(p.shape)
    out_shape[axis] = w.shape[0]
    out = np.zeros(out_shape)
    for b in range(w.shape[0]):
        nz = np.flatnonzero(w[b])
        if nz.size == 0:
            continue
        i0, i1 = nz[0], nz[-1] + 1
        part = p[(slice(None),) * axis + (slice(i0, i1),)]
        value = np.sum(part * w[b, i0:i1].reshape(shape), axis=axis)
        out[(slice(None),) * axis + (b,)] = value
    if _quadrature(quadrature) == "peak":
        out = corrected_mean_square(out, peak_corrections(f, p, edges_hz, axis=axis)[1])
    return out


# --------------------------------------------------------------------------------------------
# the peak-corrected trapezoid rule (resonance subtraction)
# --------------------------------------------------------------------------------------------
#: integration rules of computed spectra: ``mean_square(..., quadrature=...)``
QUADRATURES = ("trapezoid", "peak")


#: a fit is kept when it reproduces the PSD at the points it was fitted or checked on within this (relative)
PEAK_FIT_TOLERANCE = 0.05
#: a peak whose half-width is above this many local grid steps is resolved: no correction (the trapezoid
#: rule's error on it is below 2 exp(-2 pi * 2) ~ 7e-6 of its mean square)
PEAK_RESOLVED_STEPS = 2.0
#: a peak's correction is summed over the grid intervals within this many half-widths of it ...
PEAK_WINDOW_HALF_WIDTHS = 50.0
#: ... and at most this many intervals on each side; beyond, the Euler-Maclaurin end terms (their
#: next term is below (h/d)**2 / 60 of the first at d intervals: 1e-4 at 12). Measured against 12 to
#: 48: the MetOp-size case on 250-400 log points (32 samples, 37 channels, against 12000 points)
#: moves by at most 1e-6 in rms, the Miles and Newland oracles of tests/test_quadrature.py by
#: at most 2e-6 in mean square; what bounds the window is PEAK_WINDOW_HALF_WIDTHS (at 12
#: half-widths Miles on 80 points is off by 1.4, at 25 by 6.8e-4)
PEAK_WINDOW_INTERVALS = 12
PEAK_TAIL_TERMS = True
#: the Euler-Maclaurin end terms of the grid's own ends, ``-h**2 / 12 r'`` at the top and
#: ``+h**2 / 12 r'`` at the bottom, with ``r`` the remainder (the PSD less the models whose run
#: reaches that end) and ``r'`` the slope of the quadratic through the end's three points: a
#: resonance cut by the band's end (bus_bdf: a mode at 197 Hz of a 200 Hz band, half-width 3 Hz on
#: 1.3 Hz steps) leaves the trapezoid rule 2e-3 of the mean square, which the cancellation over a
#: whole peak removes and a cut one keeps
PEAK_END_TERMS = True


def _fit_peaks(f, q):
    """Single-mode models of the local maxima of the rows of ``q`` (M, n) on the grid ``f`` (n,).

    Returns ``(row, centre, c, z)`` over the accepted peaks (1-D arrays): the model of a peak is
    ``L(f) = 2 Re(c / (f**2 - z))`` (a pole pair at ``f**2 = z, conj(z)``, ``Im z > 0``).
    """
    m, n = q.shape
    empty = (np.zeros(0, int), np.zeros(0, int), np.zeros(0, complex), np.zeros(0, complex))
    if n < 3:
        return empty
    up = q[:, 1:] > q[:, :-1]
    is_max = np.zeros((m, n), bool)
    is_max[:, 1:-1] = up[:, :-1] & ~up[:, 1:]
    is_max[:, 0] = ~up[:, 0]
    is_max[:, -1] = up[:, -1]
    row, centre = np.nonzero(is_max & (q > 0))
    if row.size == 0:
        return empty
    x = f * f
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        # (a) three points (the maximum and its neighbours; the first or last three at the grid's
        # ends): 1/psd quadratic in x, i.e. L = a / ((x - x0)**2 + g**2) = 2 Re(c / (x - z)) with
        # z = x0 + i g, c = a / (2 i g); checked at the points two away where they exist
        t = np.clip(centre, 1, n - 2)
        idx3 = t[:, None] + np.arange(-1, 2)[None, :]
        xs, ys = x[idx3], q[row[:, None], idx3]
        y = 1.0 / ys
        s0 = (y[:, 1] - y[:, 0]) / (xs[:, 1] - xs[:, 0])
        s1 = (y[:, 2] - y[:, 1]) / (xs[:, 2] - xs[:, 1])
        curv = (s1 - s0) / (xs[:, 2] - xs[:, 0])
        slope = s0 + curv * (xs[:, 1] - xs[:, 0])
        x0 = xs[:, 1] - slope / (2.0 * curv)
        floor = y[:, 1] - slope * slope / (4.0 * curv)
        g = np.sqrt(np.abs(floor / curv))
        ok3 = (curv > 0) & (floor > 0) & (x0 > 0) & np.isfinite(curv) & np.isfinite(floor) & np.isfinite(x0)
        z3 = x0 + 1j * g
        c3 = (1.0 / curv) / (2j * g)
        for dk in (-2, 2):
            j = t + dk
            have = (j >= 0) & (j < n)
            jj = np.clip(j, 0, n - 1)
            model = 2.0 * np.real(c3 / (x[jj] - z3))
            ok3 &= ~have | (np.abs(model / q[row, jj] - 1.0) < PEAK_FIT_TOLERANCE)
        # (b) five points (the maximum and two each side), least squares: one pole pair over a
        # background, psd = (n0 + n1 s) / (s**2 + d1 s + d0) in s = (x - x_i) / x_i, kept when it
        # reproduces the five points; else (a)
        inner = (centre >= 2) & (centre <= n - 3)
        i5 = np.clip(centre, 2, n - 3)
        idx5 = i5[:, None] + np.arange(-2, 3)[None, :]
        xc = x[i5][:, None]
        sv = (x[idx5] - xc) / xc
        y5 = q[row[:, None], idx5]
        design = np.stack([np.ones_like(sv), sv, -y5 * sv, -y5], axis=-1)  # unknowns n0, n1, d1, d0
        rhs = y5 * sv * sv
        full = np.concatenate([design, rhs[..., None]], axis=-1)  # (K, 5 points, 5)
        aug = np.zeros((centre.size, 4, 5))  # the normal equations | their right-hand side
        for k in range(5):  # summed point by point, as the compiled twin does
            aug += full[:, k, :4, None] * full[:, k, None, :]
        # the normal equations are symmetric positive definite where the fit is determined:
        # L D L^T without pivoting
        ok, n0, n1, d1, d0 = _ldl4(*(aug[:, r, s] for r, s in (
            (0, 0), (0, 1), (0, 2), (0, 3), (1, 1), (1, 2), (1, 3), (2, 2), (2, 3), (3, 3),
            (0, 4), (1, 4), (2, 4), (3, 4))))
        good = inner & ok
        disc = d0 - 0.25 * d1 * d1
        zs = -0.5 * d1 + 1j * np.sqrt(np.abs(disc))
        model5 = (n0[:, None] + n1[:, None] * sv) / (sv * sv + d1[:, None] * sv + d0[:, None])
        z5 = xc[:, 0] * (1.0 + zs)
        ok5 = good & (disc > 0) & (z5.real > 0) & np.all(np.abs(model5 / y5 - 1.0) < PEAK_FIT_TOLERANCE, axis=1)
        c5 = xc[:, 0] * (n0 + n1 * zs) / (zs - np.conj(zs))
    # a sampled maximum at point i means a peak between its neighbours (at a grid end: within
    # two steps beyond it)
    lo_f = np.where(centre == 0, f[0] - 2.0 * (f[1] - f[0]), f[np.clip(centre - 1, 0, n - 1)])
    hi_f = np.where(centre == n - 1, f[-1] + 2.0 * (f[-1] - f[-2]), f[np.clip(centre + 1, 0, n - 1)])
    with np.errstate(invalid="ignore"):
        ok5 &= (np.sqrt(np.abs(z5.real)) > lo_f) & (np.sqrt(np.abs(z5.real)) < hi_f)
        ok3 &= (np.sqrt(np.abs(z3.real)) > lo_f) & (np.sqrt(np.abs(z3.real)) < hi_f)
    step = 0.5 * (f[np.clip(centre + 1, 0, n - 1)] - f[np.clip(centre - 1, 0, n - 1)])

    def unresolved(z):  # resolved peaks: no correction
        with np.errstate(invalid="ignore"):
            return np.isfinite(z) & (z.imag / (2.0 * np.sqrt(np.abs(z.real))) < PEAK_RESOLVED_STEPS * step)

    ok3 &= np.isfinite(c3) & unresolved(z3)
    ok5 &= np.isfinite(c5) & unresolved(z5)
    c = np.where(ok5, c5, c3)  # the five-point fit where it holds, else the three-point one
    z = np.where(ok5, z5, z3)
    keep = ok3 | ok5
    row, centre, keep, c, z = _fit_pairs(f, x, q, row, centre, keep, c, z)
    return row[keep], centre[keep], c[keep], z[keep]


def _end_slope_weights(f, top: bool):
    """Weights of the slope at the grid's end (top: at f[-1]) of the quadratic through its three
    end points, ``slope = w0 y0 + w1 y1 + w2 y2``."""
    x0, x1, x2 = (f[-3], f[-2], f[-1]) if top else (f[0], f[1], f[2])
    at = x2 if top else x0
    return ((2.0 * at - x1 - x2) / ((x0 - x1) * (x0 - x2)), (2.0 * at - x0 - x2) / ((x1 - x0) * (x1 - x2)),
            (2.0 * at - x0 - x1) / ((x2 - x0) * (x2 - x1)))


def _end_terms(f, q, row, c, z, has, ja, jb):
    """The Euler-Maclaurin end terms of the grid's ends (:data:`PEAK_END_TERMS`) per row: ``(bottom,
    top)``, each (M,). The remainder at an end's three points is the PSD less the models whose run
    reaches that end (subtracted peak by peak in order, as the compiled twin does)."""
    n = f.size
    out = []
    for top in (False, True):
        pts = np.arange(n - 3, n) if top else np.arange(3)
        reach = has & ((jb == n - 1) if top else (ja == 0))
        r = q[:, pts].copy()
        if np.any(reach):
            with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
                np.subtract.at(r, row[reach], _pole_value(f[pts][None, :], c[reach, None], z[reach, None]))
        w0, w1, w2 = _end_slope_weights(f, top)
        slope = w0 * r[:, 0] + w1 * r[:, 1] + w2 * r[:, 2]
        h = (f[-1] - f[-2]) if top else (f[1] - f[0])
        out.append((-1.0 if top else 1.0) * (h * h / 12.0) * slope)
    return out[0], out[1]


def _fit_pairs(f, x, q, row, centre, keep, c, z):
    """Two-mode models (:func:`~impmob_uq.physics.peak_pair.fit_pair`) where single fits fail:

    1. consecutive maxima of a row at most :data:`~impmob_uq.physics.peak_pair.PAIR_GAP` intervals
       apart where either single fit failed, left to right (a maximum joins one pair at most): an
       accepted pair replaces both models;
    2. a maximum still without a model and in no pair: two modes under it (its second mode, if
       kept, is a new entry right after it).

    Returns ``(row, centre, keep, c, z)``, in the order in which the compiled twin sums the
    corrections.
    """
    n = f.size

    def tried(i, j, r):  # fit_pair's own window and prominence tests, for all candidates at once
        half = np.maximum(2, (9 - (j - i)) // 2)
        a, b = i - half, j + half
        inside = (a >= 0) & (b <= n - 1)
        edge = np.maximum(q[r, np.clip(a, 0, n - 1)], q[r, np.clip(b, 0, n - 1)])
        return inside & (q[r, i] > PAIR_PROMINENCE * edge) & (q[r, j] > PAIR_PROMINENCE * edge)

    gap = np.diff(centre)
    cand = np.flatnonzero((row[1:] == row[:-1]) & (gap >= 2) & (gap <= PAIR_GAP) & ~(keep[1:] & keep[:-1]))
    cand = cand[tried(centre[cand], centre[cand + 1], row[cand])]
    paired = np.zeros(centre.size, bool)
    taken = -1
    for k in cand:
        if k <= taken:  # its first maximum closes the pair before
            continue
        ok, keep_i, c_i, z_i, keep_j, c_j, z_j = fit_pair(f, x, q[row[k]], centre[k], centre[k + 1],
                                                          PEAK_FIT_TOLERANCE, PEAK_RESOLVED_STEPS)
        if ok:
            keep[k], c[k], z[k] = keep_i, c_i, z_i
            keep[k + 1], c[k + 1], z[k + 1] = keep_j, c_j, z_j
            paired[k] = paired[k + 1] = True
            taken = k + 1
    second = []
    single = np.flatnonzero(~keep & ~paired)
    for k in single[tried(centre[single], centre[single], row[single])]:
        ok, keep_i, c_i, z_i, keep_j, c_j, z_j = fit_pair(f, x, q[row[k]], centre[k], centre[k],
                                                          PEAK_FIT_TOLERANCE, PEAK_RESOLVED_STEPS)
        if ok:
            keep[k], c[k], z[k] = keep_i, c_i, z_i
            if keep_j:
                second.append((k + 1, c_j, z_j))
    if second:
        at = np.array([k for k, _, _ in second])
        row, centre = np.insert(row, at, row[at - 1]), np.insert(centre, at, centre[at - 1])
        keep = np.insert(keep, at, True)
        c = np.insert(c, at, [v for _, v, _ in second])
        z = np.insert(z, at, [v for _, _, v in second])
    return row, centre, keep, c, z


def _ldl4(a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, b0, b1, b2, b3):
    """``(ok, u0, u1, u2, u3)``: the solutions of symmetric 4 x 4 systems ``A u = b`` (arrays of
    their entries, one system per element) by ``L D L^T``; ``ok`` False unless every pivot is
    positive and finite (A positive definite). The operations and their order are those of the
    compiled twin (:func:`impmob_uq.physics.peak_fused._ldl4`), so that the two agree to rounding."""
    fin = np.isfinite(a00) & np.isfinite(a01) & np.isfinite(a02) & np.isfinite(a03) & np.isfinite(a11)
    fin &= np.isfinite(a12) & np.isfinite(a13) & np.isfinite(a22) & np.isfinite(a23) & np.isfinite(a33)
    d0 = a00
    l10 = a01 / d0
    l20 = a02 / d0
    l30 = a03 / d0
    d1 = a11 - l10 * a01
    l21 = (a12 - l20 * a01) / d1
    l31 = (a13 - l30 * a01) / d1
    d2 = a22 - l20 * a02 - l21 * l21 * d1
    l32 = (a23 - l30 * a02 - l31 * l21 * d1) / d2
    d3 = a33 - l30 * a03 - l31 * l31 * d1 - l32 * l32 * d2
    ok = fin & (d0 > 0) & (d1 > 0) & (d2 > 0) & (d3 > 0) & np.isfinite(d0 * d1 * d2 * d3)
    y0 = b0
    y1 = b1 - l10 * y0
    y2 = b2 - l20 * y0 - l21 * y1
    y3 = b3 - l30 * y0 - l31 * y1 - l32 * y2
    u3 = y3 / d3
    u2 = y2 / d2 - l32 * u3
    u1 = y1 / d1 - l21 * u2 - l31 * u3
    u0 = y0 / d0 - l10 * u1 - l20 * u2 - l30 * u3
    return ok, u0, u1, u2, u3


def _pole_antiderivative(t, c, z):
    """An antiderivative of ``2 Re(c / (t**2 - z))`` (``Im z > 0``) at real ``t >= 0``: with
    ``w = sqrt(z)``, ``Re(c (ln(t - w) - ln(t + w)) / w)``, each logarithm continuous for real t
    (``t - w`` stays below the real axis, ``t + w`` right of the imaginary one)."""
    w = np.sqrt(z)
    return np.real(c * (np.log(t - w) - np.log(t + w)) / w)


def _pole_slope(f, c, z):
    """d/df of ``2 Re(c / (f**2 - z))``."""
    return np.real(-4.0 * f * c / (f * f - z) ** 2)


def _pole_value(f, c, z):
    """``2 Re(c / (f**2 - z))`` in real arithmetic."""
    d = f * f - z.real
    return 2.0 * (c.real * d - c.imag * z.imag) / (d * d + z.imag * z.imag)


def peak_corrections(f_hz, psd, edges_hz=None, axis=-1, *, use_compiled=None):
    """What the peak-corrected trapezoid rule adds to the trapezoid mean square and band mean squares.

    Resonance subtraction (singularity subtraction of the resolved-but-undersampled peaks): on a
    coarse grid the trapezoid rule errs on a resonance by about ``2 exp(-2 pi g / h)`` of its mean
    square (g its half-width, h the step), while a single mode's ``|H|**2 = 1 / ((fn**2 - f**2)**2
    + (2 zeta fn f)**2)`` has a reciprocal exactly quadratic in ``f**2``. At each local maximum of
    the sampled PSD a model ``L(f) = 2 Re(c / (f**2 - z))`` (one pole pair in ``f**2``) is fitted:

    * over the maximum and two points each side, by least squares, a pole pair over a linear
      background, ``psd = (n0 + n1 s) / (s**2 + d1 s + d0)`` in ``s = f**2 / f_i**2 - 1``
      (one mode and the others' slowly varying contribution: the asymmetry of coupled peaks);
    * else (at the grid's ends, or when (a) does not fit) through the three points around it,
      ``1 / psd`` quadratic in ``f**2``, checked at the points two away;

    * where those fail, two modes together (:func:`~impmob_uq.physics.peak_pair.fit_pair`): two
      sampled maxima at most :data:`~impmob_uq.physics.peak_pair.PAIR_GAP` intervals apart, or one
      maximum over two modes, by a quartic over a cubic in ``f**2`` (exactly two viscous modes and
      their interference), kept when it reproduces its window and two points beyond each side;

    a fit is kept when it reproduces those points within :data:`PEAK_FIT_TOLERANCE` and its pole
    is complex with ``sqrt(Re z)`` between the maximum's neighbours (a sampled maximum brackets
    the peak; at a grid end, within two steps beyond it); a peak whose half-width exceeds :data:`PEAK_RESOLVED_STEPS`
    local steps is resolved and gets none. A kept peak adds the exact integral of ``L`` (closed
    form) minus the trapezoid sum of ``L`` on the same grid points, over the grid intervals within
    :data:`PEAK_WINDOW_HALF_WIDTHS` half-widths of it (at most :data:`PEAK_WINDOW_INTERVALS` each
    side; beyond, where ``L`` is smooth on the grid, the Euler-Maclaurin end terms
    ``h**2 / 12 L'``): the trapezoid rule's own error on the model, so that the rule is exact for a single
    mode's ``|H|**2`` on any grid and the remainder ``psd - sum of L`` is left to the trapezoid
    rule; the grid's own ends add the Euler-Maclaurin end terms of that remainder
    (:data:`PEAK_END_TERMS`). A band edge inside an interval takes the interval's exact part inside the band minus its
    trapezoid sum times the fraction the trapezoid rule gives the band (:func:`band_weights`).

    Every number of a row (one sample and channel) depends on that row only. Two twins compute
    it: numpy (arrays over the peaks of a block of rows) and, with the extra ``fast``, a compiled
    one (:mod:`impmob_uq.physics.peak_fused`, scalar loops per row, 5-9 us per row of 337-500
    points with 18 sampled maxima and 7-8 corrected peaks, 3-5x faster:
    ``benchmarks/bench_quadrature.py``); they agree to rounding (6e-16 of the mean square measured).

    Parameters
    ----------
    f_hz : array_like, shape (n_f,)
        Strictly increasing frequencies [Hz].
    psd : array_like
        Spectral densities with the frequency on ``axis`` [unit^2/Hz].
    edges_hz : array_like, shape (n_bands, 2), or OctaveBands, or None
        Band edges [Hz], clipped to the grid.
    axis : int
        Frequency axis of ``psd``.
    use_compiled : bool or None
        The compiled twin (:mod:`impmob_uq.physics.peak_fused`, extra ``fast``: numba) or the
        numpy one; both give the same numbers to rounding. None: the compiled one when numba is
        installed and ``IMPMOB_UQ_NUMBA`` is not ``"0"`` (:data:`HAVE_PEAK_FUSED`).

    Returns
    -------
    total : ndarray
        ``psd`` with ``axis`` integrated out: the correction to :func:`mean_square` [unit^2].
    bands : ndarray or None
        ``psd`` with ``axis`` replaced by the band axis: the corrections to
        :func:`band_mean_square` [unit^2] (None without ``edges_hz``).
    """
    f = _grid(f_hz)
    p = np.asarray(psd, dtype=float)
    _check_axis(f, p, axis)
    axis = axis % p.ndim
    e = None if edges_hz is None else np.clip(_edges(edges_hz), f[0], f[-1])
    compiled = HAVE_PEAK_FUSED if use_compiled is None else bool(use_compiled)
    if compiled and _peak_fused is None:
        raise InputError("use_compiled: True; expected False or None without numba (the extra 'fast')")
    before, after = p.shape[:axis], p.shape[axis + 1:]
    if compiled:  # the rows in place, a view (A, n, B) of psd
        total, bands = _peak_compiled(f, p.reshape(math.prod(before), f.size, math.prod(after)), e)
        total = total.reshape(before + after)
        if bands is None:
            return total, None
        return total, np.moveaxis(bands.reshape(before + after + (e.shape[0],)), -1, axis)
    q = np.moveaxis(p, axis, -1)
    lead = q.shape[:-1]
    q = q.reshape(-1, f.size)
    total = np.zeros(q.shape[0])
    bands = None if e is None else np.zeros((q.shape[0], e.shape[0]))
    for r0 in range(0, q.shape[0], _PEAK_ROW_BLOCK):  # bounded memory; rows are independent
        t, b = _peak_block(f, q[r0:r0 + _PEAK_ROW_BLOCK], e)
        total[r0:r0 + t.size] = t
        if b is not None:
            bands[r0:r0 + t.size] = b
    total = total.reshape(lead)
    if bands is None:
        return total, None
    return total, np.moveaxis(bands.reshape(lead + (e.shape[0],)), -1, axis)


#: rows (samples x channels) of psd per block of :func:`peak_corrections`
_PEAK_ROW_BLOCK = 1024


def _edge_positions(f, edges):
    """Interval ``k`` and fraction ``tau`` of each edge (clipped to the grid), as ``_peak_block``'s ``at``."""
    n = f.size
    k = np.clip(np.searchsorted(f, edges, side="right") - 1, 0, n - 2)
    return k, (edges - f[k]) / (f[k + 1] - f[k])


def _peak_compiled(f, q3, e):
    """:func:`peak_corrections` of the rows ``q3[a, :, b]`` ((A, n, B)) by the compiled twin:
    ``total`` (A, B) and ``bands`` (A, B, n_bands) or None."""
    flat = np.zeros(0) if e is None else np.ascontiguousarray(e.reshape(-1))
    k, tau = _edge_positions(f, flat)
    total = np.empty(q3.shape[::2])
    at = np.empty(q3.shape[::2] + (flat.size,))
    _peak_fused.peak_corrections_rows(
        np.ascontiguousarray(f), q3, k.astype(np.int64), tau, flat,
        PEAK_FIT_TOLERANCE, PEAK_RESOLVED_STEPS, PEAK_WINDOW_HALF_WIDTHS, PEAK_WINDOW_INTERVALS,
        PEAK_TAIL_TERMS, PEAK_END_TERMS, total, at)
    if e is None:
        return total, None
    return total, at[..., 1::2] - at[..., 0::2]


def _peak_block(f, q, e):
    """Corrections (M,) and band corrections (M, n_bands) or None of the rows ``q`` (M, n)."""
    m, n = q.shape
    row, centre, c, z = _fit_peaks(f, q)
    # the intervals of each peak: at most J each side of it, within the half-widths of its pole
    # (a run of intervals j0..j1); the model on the points of the run and its trapezoid sums
    half = PEAK_WINDOW_INTERVALS
    pts = centre[:, None] + np.arange(-half, half + 1)[None, :]  # (K, 2J + 1) grid points
    valid = (pts >= 0) & (pts <= n - 1)
    fp = f[np.clip(pts, 0, n - 1)]
    f0 = np.sqrt(z.real)[:, None]
    reach = PEAK_WINDOW_HALF_WIDTHS * (z.imag / (2.0 * np.sqrt(z.real)))[:, None]
    inside = valid[:, :-1] & valid[:, 1:] & (fp[:, :-1] >= f0 - reach) & (fp[:, 1:] <= f0 + reach)  # (K, 2J)
    cc, zz = c[:, None], z[:, None]
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        model = _pole_value(fp, cc, zz)
        trap = np.where(inside, 0.5 * (fp[:, 1:] - fp[:, :-1]) * (model[:, :-1] + model[:, 1:]), 0.0)
    has = inside.any(axis=1)
    first = np.where(has, np.argmax(inside, axis=1), 0)  # local interval index of the run's start
    count = inside.sum(axis=1)
    k_idx = np.arange(centre.size)
    f_a = fp[k_idx, first]
    f_b = fp[k_idx, first + count]
    with np.errstate(invalid="ignore"):
        g_a = _pole_antiderivative(f_a, c, z)
        corr = np.where(has, _pole_antiderivative(f_b, c, z) - g_a - trap.sum(axis=1), 0.0)
        ja = centre - half + first  # global index of the run's first point
        jb = ja + count  # ... and of its last
        if PEAK_TAIL_TERMS:
            # beyond the run, where the grid goes on, the model is smooth: its trapezoid error
            # there is the Euler-Maclaurin end term, h**2 / 12 times the slope at the run's end
            h_a = np.where(ja > 0, f[np.clip(ja, 1, n - 1)] - f[np.clip(ja - 1, 0, n - 2)], 0.0)
            h_b = np.where(jb < n - 1, f[np.clip(jb + 1, 1, n - 1)] - f[np.clip(jb, 0, n - 2)], 0.0)
            tail_a = np.where(has, -h_a**2 * _pole_slope(f_a, c, z) / 12.0, 0.0)  # the grid before the run
            corr = corr + tail_a + np.where(has, h_b**2 * _pole_slope(f_b, c, z) / 12.0, 0.0)
        else:
            tail_a = np.zeros(centre.size)
    total = np.zeros(m)
    np.add.at(total, row, corr)  # the peaks in order, row by row
    end_a = end_b = None
    if PEAK_END_TERMS and n >= 3:
        end_a, end_b = _end_terms(f, q, row, c, z, has, ja, jb)
        total = total + end_a + end_b
    if e is None:
        return total, None
    cum = np.concatenate([np.zeros((centre.size, 1)), np.cumsum(trap, axis=1)], axis=1)  # (K, 2J + 1)
    j0 = ja  # global interval index of the run's start
    j1 = j0 + count - 1

    def at(edge):  # the correction from f[0] to edge, (M,)
        k = int(np.clip(np.searchsorted(f, edge, side="right") - 1, 0, n - 2))
        tau = (edge - f[k]) / (f[k + 1] - f[k])
        out = np.zeros(m)
        if end_a is not None:  # the grid's end terms: the bottom one from any edge above f[0], the top one at f[-1]
            if k > 0 or tau > 0:
                out = out + end_a
            if k == n - 2 and tau >= 1.0:
                out = out + end_b
        done = has & ((k > j1) | ((k == j1) & (tau >= 1.0)))
        np.add.at(out, row[done], corr[done])
        part = np.flatnonzero(has & ~done & (k >= j0))  # the edge inside the run
        if part.size:
            local = k - (centre[part] - half)  # interval k within the peak's points
            t_k = cum[part, local + 1] - cum[part, local]
            value = (_pole_antiderivative(np.full(part.size, edge), c[part], z[part]) - g_a[part]
                     - cum[part, local] - tau * t_k + tail_a[part])
            np.add.at(out, row[part], value)
        return out

    return total, np.stack([at(hi_e) - at(lo_e) for lo_e, hi_e in e], axis=-1)


# --------------------------------------------------------------------------------------------
# fractional-octave bands (IEC 61260-1, base 10)
# --------------------------------------------------------------------------------------------
#: IEC 61260 base-ten octave ratio G = 10**(3/10) [-]
OCTAVE_RATIO_BASE10 = 10.0**0.3
_R10_MANTISSA = np.array([1.0, 1.25, 1.6, 2.0, 2.5, 3.15, 4.0, 5.0, 6.3, 8.0])


@dataclass(frozen=True, eq=False)
class OctaveBands:
    """Fractional-octave bands: exact centre and edge frequencies and nominal labels.

    Attributes
    ----------
    fraction : int
        ``b`` of a 1/b-octave band set (1 octave, 3 one-third octave, ...).
    center_hz, lower_hz, upper_hz : ndarray, shape (n_bands,)
        Exact mid-band and edge frequencies [Hz] (IEC 61260-1, base 10).
    nominal_hz : ndarray, shape (n_bands,)
        Nominal mid-band frequencies [Hz] (R10 preferred numbers for b = 1 and 3, else the exact
        centre rounded to 3 significant figures).
    """

    fraction: int
    center_hz: np.ndarray
    lower_hz: np.ndarray
    upper_hz: np.ndarray
    nominal_hz: np.ndarray

    @property
    def edges_hz(self):
        """Band edges as an array of shape (n_bands, 2) [Hz]."""
        return np.stack([self.lower_hz, self.upper_hz], axis=-1)

    def __len__(self):
        return self.center_hz.size


def octave_bands(f_lo_hz, f_hi_hz, fraction=3):
    """Base-10 fractional-octave bands whose centres lie in ``[f_lo_hz, f_hi_hz]``.

    IEC 61260-1:2014 Eq. (1)-(4): ``G = 10**(3/10)``, exact centres
    ``fm = 1000 G**(x/b)`` for odd ``b`` and ``1000 G**((2x+1)/(2b))`` for even ``b``, edges
    ``fm G**(-1/(2b))`` and ``fm G**(1/(2b))``.

    Parameters
    ----------
    f_lo_hz, f_hi_hz : float
        Range [Hz]; a band is kept when its exact centre is within 2 % of the range, so that the
        nominal 20 Hz (exact 19.95 Hz) and 2000 Hz (exact 1995 Hz) bands belong to "20-2000 Hz".
    fraction : int
        ``b``: 1 for octaves, 3 for one-third octaves (6, 12, 24 allowed) [-].

    Returns
    -------
    OctaveBands
    """
    fmin, fmax = float(f_lo_hz), float(f_hi_hz)
    if not (0 < fmin < fmax and math.isfinite(fmax)):
        raise InputError(f"f_lo_hz, f_hi_hz: {f_lo_hz}, {f_hi_hz}; expected 0 < f_lo_hz < f_hi_hz [Hz]")
    if int(fraction) != fraction or fraction < 1:
        raise InputError(f"fraction: {fraction!r}; expected a positive integer (1, 3, 6, ...)")
    b = int(fraction)
    tol = 0.02
    log_g = math.log10(OCTAVE_RATIO_BASE10)

    def index_of(f):  # continuous band index x of a centre frequency f (inverse of Eq. 2/3)
        val = math.log10(f / 1000.0) / log_g * b
        return val if b % 2 else val - 0.5

    x = np.arange(math.floor(index_of(fmin * (1 - tol))), math.ceil(index_of(fmax * (1 + tol))) + 1)
    exponent = x / b if b % 2 else (2 * x + 1) / (2 * b)
    centre = 1000.0 * OCTAVE_RATIO_BASE10**exponent
    keep = (centre >= fmin * (1 - tol)) & (centre <= fmax * (1 + tol))
    centre = centre[keep]
    half = OCTAVE_RATIO_BASE10 ** (1.0 / (2 * b))
    if b in (1, 3):
        tenth = np.rint(10.0 * np.log10(centre)).astype(int)  # index in tenths of a decade
        nominal = _R10_MANTISSA[tenth % 10] * 10.0 ** (tenth // 10)
    else:
        nominal = np.array([float(f"{c:.3g}") for c in centre])
    return OctaveBands(b, centre, centre / half, centre * half, nominal)


# --------------------------------------------------------------------------------------------
# Miles' equation
# --------------------------------------------------------------------------------------------
def _positive(name, value, unit):
    arr = np.asarray(value, dtype=float)
    if not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise InputError(f"{name}: {value!r}; expected finite and > 0 [{unit}]")
    return arr


def miles_grms(fn_hz, q, asd_g2_hz):
    """Miles' equation: rms response of a base-excited SDOF under a flat input ASD [g].

    ``grms = sqrt(pi/2 * fn * Q * ASD)`` (Miles 1954; NASA-HDBK-7005 Eq. 5.1). Broadcasts.

    Parameters
    ----------
    fn_hz : array_like
        Natural frequency [Hz].
    q : array_like
        Amplification factor ``Q = 1/(2 zeta)`` [-].
    asd_g2_hz : array_like
        Input ASD at ``fn`` [g^2/Hz].

    Returns
    -------
    ndarray
        Response rms [g].
    """
    fn = _positive("fn_hz", fn_hz, "Hz")
    q = _positive("q", q, "-")
    a = _positive("asd_g2_hz", asd_g2_hz, "g^2/Hz")
    return np.sqrt(0.5 * np.pi * fn * q * a)


def miles_grms_exact(fn_hz, q, asd_g2_hz):
    """Exact rms absolute acceleration of a base-excited SDOF under a white-noise ASD [g].

    ``grms = sqrt(pi/2 * fn * ASD * (Q + 1/Q))``: the integral over 0..inf of the absolute
    transmissibility squared (paper Eq. 2), ``(1 + (2 zeta r)^2) / ((1 - r^2)^2 + (2 zeta r)^2)``,
    is ``pi fn (1 + 4 zeta^2) / (4 zeta)`` (Newland, *Random Vibrations*, Appendix 1). Miles'
    equation (:func:`miles_grms`) drops the ``1/Q`` term. Same parameters as :func:`miles_grms`.
    """
    fn = _positive("fn_hz", fn_hz, "Hz")
    q = _positive("q", q, "-")
    a = _positive("asd_g2_hz", asd_g2_hz, "g^2/Hz")
    return np.sqrt(0.5 * np.pi * fn * a * (q + 1.0 / q))
