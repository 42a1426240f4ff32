"""Adaptive analysis grid: as few points as the coupled response needs (issue 15 item 3).

The rms and band mean squares of computed spectra are trapezoid integrals on the analysis grid
(:mod:`impmob_uq.physics.spectral`). On a resonance peak (a pole at distance ``b = zeta f_k``
from the real frequency axis) the trapezoid rule on a *uniform* (in log f: locally uniform)
grid converges like ``exp(-2 pi b / h)``: the errors of the flanks cancel. A grid whose step
varies near a peak loses that cancellation and converges only like h^2, so grading the step
towards each peak (tried: steps proportional to the distance to the nearest estimated pole)
needs *more* points than a log grid for the same accuracy when the peaks are as dense as in
the shipped studies (40-100 coupled peaks over 20-2000 Hz, half-power bands of 4-5 %). What
is adaptive here is the number of points, against an error estimate:

1. the response is evaluated on a fine log reference grid (``reference_points``; its own
   error is below 1e-8 at the shipped damping) and its mean squares and band mean squares
   are the reference;
2. the grid is the log grid of n points through the band edges (so that band mean squares
   need no interpolation inside an interval), n the smallest (bisection on n) for which every
   channel's rms is within ``tolerance`` of the reference and every band mean square within
   ``band_tolerance`` (relative to max(band, ``band_floor`` x the channel's total));
3. the error estimate returned is that difference on the chosen grid.

``psd_of`` may return several samples (leading axes): all must pass, so a grid made from the
nominal and a few samples holds for the samples' shifted peaks too. Pure numerics: the
response comes from a callable, so the physics layer needs no solver
(:func:`impmob_uq.solver.adaptive_frequency_grid` wires it).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

#: default relative tolerance on the rms of every channel (mean squares: twice it)
DEFAULT_TOLERANCE = 1e-3
#: a band's tolerance is relative to max(band mean square, BAND_FLOOR x the channel's total)
BAND_FLOOR = 1e-2
#: default relative tolerance on the band mean squares (relative to max(band, BAND_FLOOR x total))
DEFAULT_BAND_TOLERANCE = 1e-2
#: points of the log reference grid
REFERENCE_POINTS = 12000
#: fewest points of a grid
MIN_POINTS = 20


@dataclass(frozen=True)
class AdaptiveGrid:
    """Result of :func:`adaptive_grid`.

    Attributes
    ----------
    f_hz : (n,) the grid [Hz]
    rms_error : float
        Largest relative rms error of a channel (over channels and samples) against the
        reference grid.
    band_error : float
        Largest error of a band mean square against the reference grid, relative to max(band,
        ``band_floor`` x the channel's total).
    converged : bool
        False when no grid up to ``max_points`` met the tolerance (the largest is returned).
    """

    f_hz: np.ndarray
    rms_error: float
    band_error: float
    converged: bool


def _as_batch(psd, n_f):
    a = np.asarray(psd, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.shape[-2] != n_f:
        raise InputError(f"adaptive_grid: the response has shape {a.shape}; expected (..., {n_f}, n_channels)")
    return a.reshape((-1,) + a.shape[-2:])  # (B, F, C)


def _mean_squares(f, p, edges):
    """Trapezoid mean squares (B, C) and band mean squares (n_bands, B, C) on the grid f."""
    w = np.zeros(f.size)
    half = 0.5 * np.diff(f)
    w[:-1] += half
    w[1:] += half
    total = np.einsum("bfc,f->bc", p, w)
    if edges is None:
        return total, None
    bands = []
    for lo, hi in edges:
        inside = (f >= lo * (1 - 1e-12)) & (f <= hi * (1 + 1e-12))
        ix = np.flatnonzero(inside)
        if ix.size < 2:
            bands.append(np.zeros_like(total))
            continue
        fs = f[ix]
        wb = np.zeros(fs.size)
        hb = 0.5 * np.diff(fs)
        wb[:-1] += hb
        wb[1:] += hb
        bands.append(np.einsum("bfc,f->bc", p[:, ix], wb))
    return total, np.asarray(bands)


def _grid(fmin, fmax, n, edges):
    f = np.geomspace(fmin, fmax, int(n))
    if edges is not None:
        f = np.unique(np.concatenate([f, edges.ravel()]))
        f = f[np.concatenate([[True], np.diff(f) > 1e-6 * f[1:]])]  # an edge next to a log point: one
        f[-1] = fmax
    return f


def adaptive_grid(psd_of, f_min_hz: float, f_max_hz: float, *, tolerance: float = DEFAULT_TOLERANCE,
                  band_edges_hz=None, reference_points: int = REFERENCE_POINTS, max_points: int | None = None,
                  band_floor: float = BAND_FLOOR, band_tolerance: float = DEFAULT_BAND_TOLERANCE) -> AdaptiveGrid:
    """The smallest log grid (through the band edges) on [f_min_hz, f_max_hz] on which the
    trapezoid rms of every channel of ``psd_of`` is within ``tolerance`` (relative) of its value
    on the reference grid, and every band mean square within ``band_tolerance`` (module docstring).

    Parameters
    ----------
    psd_of : callable (n,) grid [Hz] -> (..., n, n_channels) PSDs (any leading sample axes)
    f_min_hz, f_max_hz : float [Hz]
    tolerance : float
        Relative tolerance on every channel's rms.
    band_edges_hz : (n_bands, 2) or OctaveBands or None
        Bands whose mean squares must be right too; their edges (clipped to the range) become
        grid points.
    reference_points : int
        Points of the log reference grid (the error is measured against it).
    max_points : int or None
        Most points of the result (default ``reference_points // 4``); ``converged`` is False
        when even that grid misses the tolerance.
    band_floor : float
    band_tolerance : float
        Tolerance on the band mean squares, relative to max(band, ``band_floor`` x total).

    Returns
    -------
    AdaptiveGrid
    """
    fmin, fmax = float(f_min_hz), float(f_max_hz)
    if not (0 < fmin < fmax and np.isfinite(fmax)):
        raise InputError(f"adaptive_grid: range {f_min_hz!r}-{f_max_hz!r} Hz; expected 0 < f_min_hz < f_max_hz")
    if not (0 < tolerance < 0.5):
        raise InputError(f"adaptive_grid: tolerance {tolerance!r}; expected 0 < tolerance < 0.5 (relative rms)")
    if int(reference_points) < 100:
        raise InputError(f"adaptive_grid: reference_points {reference_points!r}; expected at least 100")
    n_max = int(reference_points) // 4 if max_points is None else int(max_points)
    if n_max < MIN_POINTS:
        raise InputError(f"adaptive_grid: max_points {max_points!r}; expected at least {MIN_POINTS}")
    edges = None
    if band_edges_hz is not None:
        edges = np.asarray(getattr(band_edges_hz, "edges_hz", band_edges_hz), dtype=float).reshape(-1, 2)
        edges = np.clip(edges, fmin, fmax)
        edges = edges[edges[:, 1] > edges[:, 0]]
    f_ref = _grid(fmin, fmax, reference_points, edges)
    ms_ref, band_ref = _mean_squares(f_ref, _as_batch(psd_of(f_ref), f_ref.size), edges)
    scale = np.where(ms_ref > 0, ms_ref, np.inf)
    base = None if edges is None else np.maximum(band_ref, band_floor * ms_ref[None])
    base = None if base is None else np.where(base > 0, base, np.inf)

    def errors(n):
        f = _grid(fmin, fmax, n, edges)
        ms, band = _mean_squares(f, _as_batch(psd_of(f), f.size), edges)
        rms_err = float(np.max(np.abs(np.sqrt(ms / scale) - 1.0), initial=0.0))
        band_err = 0.0 if edges is None else float(np.max(np.abs(band - band_ref) / base, initial=0.0))
        return f, rms_err, band_err

    def ok(e):
        return e[1] <= tolerance and e[2] <= band_tolerance

    lo, hi = MIN_POINTS, n_max
    e_hi = errors(hi)
    if not ok(e_hi):
        return AdaptiveGrid(e_hi[0], e_hi[1], e_hi[2], False)
    e_lo = errors(lo)
    if ok(e_lo):
        return AdaptiveGrid(e_lo[0], e_lo[1], e_lo[2], True)
    while hi - lo > 1:  # smallest passing n (the error falls with n, up to rounding of the flanks)
        mid = (lo + hi) // 2
        e = errors(mid)
        if ok(e):
            hi, e_hi = mid, e
        else:
            lo = mid
    return AdaptiveGrid(e_hi[0], e_hi[1], e_hi[2], True)
