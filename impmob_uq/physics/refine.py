"""Per-sample refinement of the rms where each sample's own response is under-resolved (issue 15 item 3).

A common grid (the adaptive one of :mod:`impmob_uq.physics.grid`, or any grid) serves every
sample of a design: its PSDs give the percentiles, its points are what every sample shares. The
rms needs more points where a sample's own peaks sit, and sampled peaks wander over the band, so a
common grid fine enough for every sample is large. Here each sample gets E points of its own,
placed by bisection where its own response on the common grid says the rule errs (one (S, E)
solve per chunk):

* **Which intervals** (:func:`interval_errors`): on the common grid, each interval's error
  indicator for a sample is the difference between the trapezoid rule and the integral of the
  quadratic through the interval's points and a neighbour (the mean of the two such quadratics inside the grid), relative to the channel's
  mean square, largest over channels: the ``h**3 psd'' / 12`` term that an under-resolved peak
  makes large. An interval ranks as the worst of itself and its :data:`SPREAD` neighbours.
* **Where** (:func:`bisection_points`): the E intervals ranked worst get their midpoints (with
  more points than intervals, the extra ones subdivide the highest-ranked intervals evenly). One
  point per interval, not a dense patch: the union grid's steps change by a factor of two at
  most. A denser patch at a peak's top breaks the trapezoid rule's cancellation across the
  peak, and the peak rule then takes the peak as resolved while its flanks are still coarse.
  Measured on metop_panel_uq (64 held-out samples, a 200-point log grid + 128, peak rule): one
  round of bisection misses by 1.5e-3 at most, two rounds of 64 (the second on the union grid)
  by 4.2e-3.
* **The rule** (:func:`union_mean_square`): each sample's mean squares on the union of the common
  grid and its own points, by the trapezoid or the peak-corrected rule
  (:func:`~impmob_uq.physics.spectral.peak_corrections`), one sample at a time.

Measured (``benchmarks/bench_refine.py``: a 250-point log grid + E = 150, the peak rule, 64
held-out samples against 30000 points): within 1e-3 on quick, metop_panel_uq (6.5e-4),
metop_panel_uq_plate, bus_bdf (9.7e-4, with the peak rule's two-mode fits and end terms),
metop_panel_acoustic (6.5e-4), metop_panel_fe and two_dof; metop_panel_equipment's measured data
(1 % noise per line) stay at 1.7e-2, within 8.5e-4 with its noise-free model on the same lines.

Every number of a sample depends on that sample's rows only (no chunk or n_jobs dependence):
the solver is called with per-sample frequencies (:func:`impmob_uq.solver.solve` with an (S, E)
grid). Only the rms is refined: band mean squares and kept PSDs stay on the
common grid. Pure numerics: the response comes from a callable (:func:`refine`), so this
layer needs no solver.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from .spectral import QUADRATURES, peak_corrections

#: an interval ranks as the worst of itself and its SPREAD neighbours on each side (whole peaks
#: get refined: the trapezoid rule's errors on the flanks of a resolved peak cancel its error at
#: the top, so refining the top alone errs more)
SPREAD = 1


def check_refine_points(n_points) -> int:
    """``refine_points`` as an int >= 0 (InputError naming the field otherwise)."""
    if isinstance(n_points, bool) or not isinstance(n_points, (int, np.integer)) or n_points < 0:
        raise InputError(f"refine_points: {n_points!r}; expected an integer >= 0 (points per sample; 0 = off)")
    return int(n_points)


def _rows_grid(f, s):
    """``f`` as (S, n): a 1-D grid repeated, or the per-sample grids."""
    f = np.asarray(f, dtype=float)
    return np.broadcast_to(f, (s, f.shape[-1])) if f.ndim == 1 else f


def _quadratic_integral(xa, xb, x0, x1, x2, y0, y1, y2):
    """Integral over [xa, xb] of the quadratic through (x0, y0), (x1, y1), (x2, y2) (abscissae (S, m),
    ordinates (S, m, C)), in coordinates relative to x1."""
    a, b, u0, u2 = xa - x1, xb - x1, x0 - x1, x2 - x1

    def prim(t, p, q):  # integral from 0 to t of (x - p)(x - q)
        return t**3 / 3.0 - (p + q) * t**2 / 2.0 + p * q * t

    w0 = (prim(b, 0.0, u2) - prim(a, 0.0, u2)) / (u0 * (u0 - u2))
    w1 = (prim(b, u0, u2) - prim(a, u0, u2)) / (u0 * u2)
    w2 = (prim(b, u0, 0.0) - prim(a, u0, 0.0)) / (u2 * (u2 - u0))
    return w0[..., None] * y0 + w1[..., None] * y1 + w2[..., None] * y2


def interval_errors(f_hz, psd, mean_squares=None) -> np.ndarray:
    """Error indicator of the trapezoid rule on each interval of each sample's grid (module docstring).

    Parameters
    ----------
    f_hz : (n,) or (S, n) strictly increasing [Hz]
    psd : (S, n, C)
    mean_squares : (S, C) or None (the trapezoid sums)

    Returns
    -------
    (S, n - 1): largest over channels of |quadratic - trapezoid| / mean square.
    """
    p = np.asarray(psd, dtype=float)
    s, n = p.shape[:2]
    f = np.asarray(f_hz, dtype=float)
    if f.ndim == 2 and f.shape[0] > 1 and f.strides[0] == 0:
        f = f[:1]  # one grid broadcast over the samples: its weights once (the same numbers)
    f = f[None] if f.ndim == 1 else f
    h = np.diff(f, axis=-1)
    trap = 0.5 * h[..., None] * (p[:, 1:] + p[:, :-1])
    if mean_squares is None:
        mean_squares = trap.sum(axis=1)
    if n < 3:
        return np.zeros((s, n - 1))
    x0, x1, x2 = f[:, :-2], f[:, 1:-1], f[:, 2:]
    y0, y1, y2 = p[:, :-2], p[:, 1:-1], p[:, 2:]
    left = _quadratic_integral(x0, x1, x0, x1, x2, y0, y1, y2)  # triple j over [x_j, x_j+1]
    right = _quadratic_integral(x1, x2, x0, x1, x2, y0, y1, y2)  # triple j over [x_j+1, x_j+2]
    est = np.empty_like(trap)
    est[:, 0] = left[:, 0]
    est[:, -1] = right[:, -1]
    est[:, 1:-1] = 0.5 * (right[:, :-1] + left[:, 1:])
    ms = np.asarray(mean_squares, dtype=float)
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.abs(est - trap) / np.where(ms > 0, ms, np.inf)[:, None, :]
    return np.max(np.where(np.isfinite(err), err, 0.0), axis=-1)


def bisection_points(f_hz, psd, n_points: int, mean_squares=None) -> np.ndarray:
    """Each sample's ``n_points`` new frequencies: midpoints of its worst intervals (module docstring).

    Parameters
    ----------
    f_hz : (n,) or (S, n) each sample's current grid [Hz]
    psd : (S, n, C) its PSDs there
    n_points : int >= 1
    mean_squares : (S, C) or None

    Returns
    -------
    (S, n_points) [Hz], sorted per row, strictly inside the grid and distinct from its points.
    """
    e = check_refine_points(n_points)
    if e < 1:
        raise InputError(f"refine_points: {n_points!r}; expected at least 1 point per sample to place")
    p = np.asarray(psd, dtype=float)
    if p.ndim != 3:
        raise InputError(f"bisection_points: psd has shape {p.shape}; expected (samples, frequencies, channels)")
    s, n = p.shape[:2]
    f = _rows_grid(f_hz, s)
    if f.shape != (s, n):
        raise InputError(f"bisection_points: grid shape {np.shape(f_hz)}; expected ({n},) or ({s}, {n})")
    score = interval_errors(f, p, mean_squares)
    for _ in range(SPREAD):  # an interval ranks as its worst neighbour: whole peaks get refined
        score = np.maximum(score, np.maximum(np.pad(score[:, 1:], ((0, 0), (0, 1))), np.pad(score[:, :-1], ((0, 0), (1, 0)))))
    order = np.argsort(-score, axis=-1, kind="stable")  # worst first
    m = n - 1
    counts = np.zeros((s, m), dtype=int)
    full, rest = divmod(e, m)
    counts += full
    rows = np.arange(s)[:, None]
    counts[rows, order[:, :rest]] += 1
    # every row has e points, interval by interval: point r (1..c) of an interval given c points sits
    # at fraction r / (c + 1)
    flat = counts.ravel()
    j = np.repeat(np.tile(np.arange(m), s), flat).reshape(s, e)
    start = np.cumsum(flat) - flat
    c = np.repeat(flat, flat)
    r = np.arange(s * e) - np.repeat(start, flat) + 1
    frac = (r / (c + 1)).reshape(s, e)
    return f[rows, j] + (f[rows, j + 1] - f[rows, j]) * frac


def merge_grids(f_hz, psd, f_extra, psd_extra):
    """Each sample's union grid and PSDs, sorted: (S, n + e) and (S, n + e, C)."""
    p, pe = np.asarray(psd, dtype=float), np.asarray(psd_extra, dtype=float)
    s = p.shape[0]
    f = _rows_grid(f_hz, s)
    fu = np.concatenate([f, np.asarray(f_extra, dtype=float)], axis=-1)
    order = np.argsort(fu, axis=-1, kind="stable")
    fu = np.take_along_axis(fu, order, axis=-1)
    pu = np.take_along_axis(np.concatenate([p, pe], axis=1), order[..., None], axis=1)
    return fu, pu


def union_mean_square(f_union, psd_union, quadrature: str = "trapezoid") -> np.ndarray:
    """Mean squares (S, C) of each sample on its own grid ``f_union`` (S, n) by ``quadrature``:
    the trapezoid sums along frequency (numpy's sequential sum), plus the peak corrections of
    :func:`~impmob_uq.physics.spectral.peak_corrections` computed sample by sample."""
    if quadrature not in QUADRATURES:
        raise InputError(f"quadrature: {quadrature!r}; expected one of {list(QUADRATURES)}")
    f = np.asarray(f_union, dtype=float)
    p = np.asarray(psd_union, dtype=float)
    h = 0.5 * np.diff(f, axis=-1)[..., None]
    ms = np.sum(h * (p[:, 1:] + p[:, :-1]), axis=1)
    if quadrature == "peak":
        for i in range(p.shape[0]):
            ms[i] = ms[i] + peak_corrections(f[i], p[i], axis=0)[0]
    return ms


def refine(f_hz, psd, psd_of, n_points: int, *, quadrature: str = "trapezoid"):
    """Each sample's mean squares after ``n_points`` of its own points (module docstring).

    Parameters
    ----------
    f_hz : (n,) the common grid [Hz]
    psd : (S, n, C) the samples' PSDs on it
    psd_of : callable (S, E) per-sample frequencies [Hz] -> (S, E, C) PSDs of the same samples
    n_points : int >= 0
        E, points per sample (0: the mean squares on the common grid, ``psd_of`` not called).
    quadrature : {"trapezoid", "peak"}

    Returns
    -------
    mean_squares : (S, C)
    f_union : (S, n + E) each sample's grid [Hz]
    """
    p = np.asarray(psd, dtype=float)
    fu, pu = _rows_grid(f_hz, p.shape[0]), p
    if check_refine_points(n_points):
        fe = bisection_points(fu, pu, n_points)
        pe = np.asarray(psd_of(fe), dtype=float)
        if pe.shape != fe.shape + p.shape[-1:]:
            raise InputError(f"refine: psd_of returned shape {pe.shape}; expected {fe.shape + p.shape[-1:]}")
        fu, pu = merge_grids(fu, pu, fe, pe)
    return union_mean_square(fu, pu, quadrature), np.array(fu)
