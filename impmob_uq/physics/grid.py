"""Adaptive analysis grid: as few points as the coupled response needs (issue 15 item 3).

The rms and band mean squares of computed spectra are trapezoid integrals on the analysis grid
(:mod:`impmob_uq.physics.spectral`), or, with ``quadrature="peak"``, the peak-corrected trapezoid
rule, whose errors the search below measures instead (the placement is the same); the grid is the
only freedom. The numerics behind it:

* **Uniform steps of a smooth map converge exponentially.** Write the grid as ``ln f = U(t)`` at
  integer ``t``. The trapezoid sum in f weighs point i by ``(f[i+1] - f[i-1]) / 2``, which is
  ``f' (1 + U''/2 + U'**2/6 + U'''/(6 U'))`` with ``f' = df/dt``: the trapezoid rule in ``t`` of
  ``P f'``, whose error on a resonance (a pole at ``u_k + i b_k`` in ``u = ln f``, ``b_k`` about
  the modal damping ratio) is ``2 A_k exp(-2 pi b_k rho_k)`` times a phase factor (``A_k`` the
  peak's mean square, ``rho_k = dt/du`` the density there, points per unit of ln f), plus the
  weight terms. ``U'**2/6 = h**2/6`` is second order (h the step in ln f); ``U''/2 = h (dh/du)/2``
  is an error wherever the step changes, so the step must change slowly across a peak's flanks.
  Grading the step to the distance of the nearest peak, point by point, breaks both (a first
  attempt: it needed more points than a log grid).
* **Placement "peaks".** Each peak of the reference response of every pilot row (the nominal and
  a few samples; every channel) gets the density ``rho_k = ln(2 s_k / eps) / (2 pi b_k)`` over
  ``PEAK_HALF_WIDTHS`` half-widths (``s_k`` its share of the channel's mean square, taken as
  ``pi b_k g_max / total``; ``b_k`` its half-width at half prominence in ln f; ``eps`` twice the
  rms tolerance); a peak whose share is below ``eps / 2`` needs none. The density is at least
  ``1 / base_step``, spread over +- ``smooth_width`` in ln f (a running maximum) and smoothed (a
  Gaussian of half that width), so that the map is smooth on the scale of the flanks. The band
  edges are grid points: between consecutive edges the points are uniform in ``t``, their number
  rounded per band (a step change of a few % at an edge).
* **Placement "log"**: a log grid of n points (no inserted edges: an edge inserted between two
  log points is a local step change; on the main study it tripled the rms error of samples).
  **"auto"** (the default) searches both on the same reference and keeps the smaller grid:
  "peaks" wins where the peaks are isolated, a log grid can where they fill the range.
* **The number of points is found against measured errors**: bisection on n (the density
  scaled), the smallest n on which every channel's rms of every pilot row is within
  ``tolerance`` of its value on the fine reference grid (and, only when asked, every band mean
  square within ``band_tolerance``). The errors on the chosen grid are the returned estimates,
  per pilot row.

* **With the peak rule** (``quadrature="peak"``) the held-out check rows size the grid too
  (``check_rms_errors`` are then in-sample), every row within :data:`PEAK_SIZING_MARGIN` of the
  tolerance, and n is taken only when ``n + max(2, PEAK_SAFETY_FRACTION n)`` passes as well: its
  error on a peak it misfits depends on where the grid falls (not monotone in n, scattered over
  samples), and sized at the tolerance on the nominal and 16 pilots, 32 held-out samples missed it
  by up to 2.5x (``benchmarks/bench_adaptive_grid.py --quadrature peak``). The trapezoid rule's
  sizing is unchanged.

Band mean squares are not bound by default: a band is an open interval of the trapezoid rule,
with end terms ``h**2/12 (g'(b) - g'(a))`` that are large when a peak sits on an edge; a 1e-2
band tolerance needed 2-3 x the points the rms needs. Their error is measured (with
:func:`~impmob_uq.physics.spectral.band_mean_square`, as the study computes them) and reported.

The estimate holds for the pilot rows, which placed the points and chose their number; a sample
whose peaks are sharper than, or away from, the pilot's can be off by more. Held-out check rows
(``check_of``), used for nothing else, give an out-of-sample estimate (``check_rms_errors``);
``benchmarks/bench_adaptive_grid.py`` compares both with more held-out samples.
Pure numerics: the response comes from a callable, so the physics layer needs no solver
(:func:`impmob_uq.solver.adaptive_frequency_grid` wires it).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from .spectral import QUADRATURES, band_mean_square, peak_corrections, trapezoid_weights

#: default relative tolerance on the rms of every channel (mean squares: twice it)
DEFAULT_TOLERANCE = 1e-3
#: a band's error is relative to max(band mean square, BAND_FLOOR x the channel's total)
BAND_FLOOR = 1e-2
#: default band tolerance: None, the band error is estimated and reported, not bound
DEFAULT_BAND_TOLERANCE = None
#: points of the log reference grid (0.04 % steps at 20-2000 Hz: its own error is below 1e-8
#: down to 0.5 % damping)
REFERENCE_POINTS = 12000
#: fewest points of a grid
MIN_POINTS = 20
#: largest step in ln f of the floor density of placement "peaks", before scaling [-]
BASE_STEP = 0.05
#: half-widths of a peak over which its density holds
PEAK_HALF_WIDTHS = 4.0
#: each peak's density is spread over +- this in ln f, then smoothed
SMOOTH_WIDTH = 0.1
PLACEMENTS = ("auto", "peaks", "log")
DEFAULT_PLACEMENT = "auto"
#: with ``quadrature="peak"``: n passes when the errors of the sizing rows are within this fraction of
#: the tolerance (the peak rule's errors scatter from sample to sample: a grid sized at the tolerance
#: on 17 rows misses it on held-out samples)
PEAK_SIZING_MARGIN = 0.5
#: with ``quadrature="peak"``: n is accepted only when n + max(2, n * PEAK_SAFETY_FRACTION) passes too
#: (the error is not monotone in n: an n that passes by the phases of the pilots' peaks is not taken)
PEAK_SAFETY_FRACTION = 0.03


@dataclass(frozen=True)
class AdaptiveGrid:
    """Result of :func:`adaptive_grid`.

    Attributes
    ----------
    f_hz : (n,) the grid [Hz]
    rms_error : float
        Largest relative rms error of a channel (over channels and pilot rows) against the
        reference grid.
    band_error : float
        Largest error of a band mean square (over bands, channels and pilot rows) against the
        reference grid, relative to max(band, ``band_floor`` x the channel's total); 0 without
        bands.
    converged : bool
        False when no grid up to ``max_points`` met the tolerance (the largest is returned).
    row_rms_errors, row_band_errors : (B,) ndarray
        The same per pilot row (the leading axes of the response, flattened).
    reference_points : int
        Points of the reference grid.
    placement : str
        ``"peaks"`` or ``"log"`` (for ``"auto"``: the one chosen).
    n_peaks : int
        Peaks (over rows and channels) that set the density of ``"peaks"``.
    check_rms_errors : (H,) ndarray
        rms error (largest over channels, against the reference grid) of each held-out check
        row (``check_of``): rows that neither placed the points nor chose their number, so their
        errors are an out-of-sample estimate for the samples of a design; empty without them.
        With ``quadrature="peak"`` the check rows size the grid with the pilots: in-sample.
    """

    f_hz: np.ndarray
    rms_error: float
    band_error: float
    converged: bool
    row_rms_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    row_band_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))
    reference_points: int = REFERENCE_POINTS
    placement: str = DEFAULT_PLACEMENT
    n_peaks: int = 0
    check_rms_errors: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def n_rows(self) -> int:
        """Pilot rows the estimate holds for."""
        return int(self.row_rms_errors.size)

    @property
    def check_rms_error(self) -> float:
        """Largest rms error of the held-out check rows (nan without them)."""
        return float(self.check_rms_errors.max()) if self.check_rms_errors.size else float("nan")


def _as_batch(psd, n_f):
    a = np.asarray(psd, dtype=float)
    if a.ndim == 1:
        a = a[:, None]
    if a.shape[-2] != n_f:
        raise InputError(f"adaptive_grid: the response has shape {a.shape}; expected (..., {n_f}, n_channels)")
    return a.reshape((-1,) + a.shape[-2:])  # (B, F, C)


def _mean_squares(f, p, edges, quadrature="trapezoid"):
    """Mean squares (B, C) and band mean squares (B, n_bands, C) on the grid f by ``quadrature``,
    as the study computes them (:mod:`impmob_uq.physics.spectral`)."""
    total = np.einsum("bfc,f->bc", p, trapezoid_weights(f))
    if quadrature == "peak":
        total = total + peak_corrections(f, p, axis=-2)[0]
    return total, None if edges is None else band_mean_square(f, p, edges, axis=-2, quadrature=quadrature)


def _dedupe(f):
    f = np.unique(f)
    return f[np.concatenate([[True], np.diff(f) > 1e-9 * f[1:]])]


def _reference_grid(fmin, fmax, n, edges):
    """Log grid with the band edges inserted (fine enough that the insertions do not matter)."""
    f = np.geomspace(fmin, fmax, int(n))
    if edges is not None:
        f = np.unique(np.concatenate([f, edges.ravel()]))
        f = f[np.concatenate([[True], np.diff(f) > 1e-6 * f[1:]])]  # an edge next to a log point: one
        f[-1] = fmax
    return f


def _breaks(fmin, fmax, edges):
    """Segment ends [Hz]: the range ends and the band edges."""
    b = [fmin, fmax] if edges is None else np.concatenate([[fmin, fmax], edges.ravel()])
    return _dedupe(np.clip(b, fmin, fmax))


def peak_density(f_ref, psd_ref, mean_squares, tolerance, *, base_step=BASE_STEP, smooth_width=SMOOTH_WIDTH):
    """Points per unit of ln f that the peaks of the reference response need (module docstring).

    Parameters
    ----------
    f_ref : (F,) reference grid [Hz] (log spaced)
    psd_ref : (B, F, C) response on it
    mean_squares : (B, C) its mean squares
    tolerance : float
        Relative rms tolerance.
    base_step : float
        Largest step in ln f (the floor density is ``1 / base_step``).
    smooth_width : float
        Half-width in ln f of the running maximum; the Gaussian smoothing has half of it.

    Returns
    -------
    rho : (F,) density on ``f_ref`` [1/unit of ln f]
    n_peaks : int
        Peaks that need points.
    """
    from scipy.ndimage import gaussian_filter1d, maximum_filter1d
    from scipy.signal import find_peaks, peak_widths

    u = np.log(f_ref)
    du = np.gradient(u)
    eps = 2.0 * tolerance
    rho = np.full(u.size, 1.0 / base_step)
    n_peaks = 0
    g_all = psd_ref * f_ref[None, :, None]  # the integrand in ln f
    for b in range(g_all.shape[0]):
        for c in range(g_all.shape[2]):
            g, total = g_all[b, :, c], mean_squares[b, c]
            if not (total > 0 and np.all(np.isfinite(g))):
                continue
            pk, prop = find_peaks(g, prominence=1e-3 * g.max())
            if pk.size == 0:
                continue
            half = 0.5 * peak_widths(g, pk, rel_height=0.5, prominence_data=(
                prop["prominences"], prop["left_bases"], prop["right_bases"]))[0] * du[pk]
            half = np.maximum(half, du[pk])
            need = 2.0 * np.minimum(np.pi * half * g[pk] / total, 1.0) / eps
            keep = need > 1.0
            for k, hb, nd in zip(pk[keep], half[keep], need[keep]):
                lo, hi = np.searchsorted(u, [u[k] - PEAK_HALF_WIDTHS * hb, u[k] + PEAK_HALF_WIDTHS * hb])
                np.maximum(rho[lo:hi + 1], max(np.log(nd), 1.0) / (2 * np.pi * hb), out=rho[lo:hi + 1])
                n_peaks += 1
    if n_peaks and smooth_width > 0:
        w = max(round(smooth_width / float(np.median(du))), 1)
        rho = gaussian_filter1d(maximum_filter1d(rho, 2 * w + 1, mode="nearest"), w / 2, mode="nearest")
    return rho, n_peaks


def _placed_grid(u_ref, cum, n, breaks_hz):
    """About n points, uniform in the cumulative density ``cum`` (on ``u_ref = ln f``) between
    consecutive breaks [Hz], an integer number of intervals per segment; the breaks exactly."""
    cb = np.interp(np.log(breaks_hz), u_ref, cum)
    dc = np.diff(cb)
    m = np.maximum(1, np.rint((int(n) - 1) * dc / (cb[-1] - cb[0])).astype(int))
    c = np.concatenate([np.linspace(cb[j], cb[j + 1], m[j] + 1)[:-1] for j in range(dc.size)] + [cb[-1:]])
    f = np.exp(np.interp(c, cum, u_ref))
    f[np.cumsum(np.concatenate([[0], m]))] = breaks_hz
    return np.clip(f, breaks_hz[0], breaks_hz[-1])


def adaptive_grid(psd_of, f_min_hz: float, f_max_hz: float, *, tolerance: float = DEFAULT_TOLERANCE,
                  band_edges_hz=None, reference_points: int = REFERENCE_POINTS, max_points: int | None = None,
                  band_floor: float = BAND_FLOOR, band_tolerance: float | None = DEFAULT_BAND_TOLERANCE,
                  placement: str = DEFAULT_PLACEMENT, base_step: float = BASE_STEP,
                  smooth_width: float = SMOOTH_WIDTH, check_of=None, quadrature: str = "trapezoid",
                  safety: float | None = None) -> AdaptiveGrid:
    """The smallest grid on [f_min_hz, f_max_hz] on which the rms (by ``quadrature``) of every channel of
    every row of ``psd_of`` is within ``tolerance`` (relative) of its value on the reference
    grid; every band mean square within ``band_tolerance`` if that is given (module docstring).

    Parameters
    ----------
    psd_of : callable (n,) grid [Hz] -> (..., n, n_channels) PSDs (any leading axes: the pilot
        rows, e.g. the nominal and a few samples; all must pass)
    f_min_hz, f_max_hz : float [Hz]
    tolerance : float
        Relative tolerance on every channel's rms.
    band_edges_hz : (n_bands, 2) or OctaveBands or None
        Bands whose mean squares are estimated (and bound with ``band_tolerance``); with
        placement ``"peaks"`` their edges (clipped to the range) are grid points.
    reference_points : int
        Points of the log reference grid (the error is measured against it).
    max_points : int or None
        Most points of the result (default ``reference_points // 4``); ``converged`` is False
        when even that grid misses the tolerance.
    band_floor : float
    band_tolerance : float or None
        Tolerance on the band mean squares, relative to max(band, ``band_floor`` x total); None:
        estimated, not bound.
    placement : {"auto", "peaks", "log"}
        Density from the peaks of the reference response, a log grid, or (``"auto"``) the
        smaller of the two passing grids (both measured on the same reference).
    base_step, smooth_width : float
        Floor density and smoothing of ``"peaks"`` (steps and widths in ln f).
    check_of : callable or None
        Like ``psd_of``, for held-out check rows (e.g. other samples): evaluated on the reference
        grid and on the chosen grid only, their errors are reported (``check_rms_errors``), not
        bound. With ``quadrature="peak"`` they are sizing rows like the pilots (module docstring).
    quadrature : {"trapezoid", "peak"}
        The rule of the rms and band mean squares on the grid (the reference's too):
        :func:`~impmob_uq.physics.spectral.mean_square`. With ``"peak"`` every sizing row's rms
        must be within :data:`PEAK_SIZING_MARGIN` x ``tolerance``.
    safety : float or None
        n is accepted only when ``n + max(2, safety * n)`` passes too; None:
        :data:`PEAK_SAFETY_FRACTION` with the peak rule, 0 (none) with the trapezoid rule.

    Returns
    -------
    AdaptiveGrid
    """
    fmin, fmax = float(f_min_hz), float(f_max_hz)
    if not (0 < fmin < fmax and np.isfinite(fmax)):
        raise InputError(f"adaptive_grid: range {f_min_hz!r}-{f_max_hz!r} Hz; expected 0 < f_min_hz < f_max_hz")
    if not (0 < tolerance < 0.5):
        raise InputError(f"adaptive_grid: tolerance {tolerance!r}; expected 0 < tolerance < 0.5 (relative rms)")
    if band_tolerance is not None and not (0 < band_tolerance < 1):
        raise InputError(f"adaptive_grid: band_tolerance {band_tolerance!r}; expected None or 0 < band_tolerance < 1")
    if placement not in PLACEMENTS:
        raise InputError(f"adaptive_grid: placement {placement!r}; expected one of {list(PLACEMENTS)}")
    if quadrature not in QUADRATURES:
        raise InputError(f"adaptive_grid: quadrature {quadrature!r}; expected one of {list(QUADRATURES)}")
    if int(reference_points) < 100:
        raise InputError(f"adaptive_grid: reference_points {reference_points!r}; expected at least 100")
    peak = quadrature == "peak"
    safety = (PEAK_SAFETY_FRACTION if peak else 0.0) if safety is None else safety
    if not (0 <= float(safety) < 1):
        raise InputError(f"adaptive_grid: safety {safety!r}; expected None or 0 <= safety < 1 (a fraction of n)")
    safety = float(safety)
    n_max = int(reference_points) // 4 if max_points is None else int(max_points)
    if n_max < MIN_POINTS:
        raise InputError(f"adaptive_grid: max_points {max_points!r}; expected at least {MIN_POINTS}")
    if not (0 < base_step < 1) or not (0 <= smooth_width < 1):
        raise InputError(f"adaptive_grid: base_step {base_step!r}, smooth_width {smooth_width!r}; expected "
                         "0 < base_step < 1 and 0 <= smooth_width < 1 (in ln f)")
    edges = None
    if band_edges_hz is not None:
        edges = np.asarray(getattr(band_edges_hz, "edges_hz", band_edges_hz), dtype=float).reshape(-1, 2)
        edges = np.clip(edges, fmin, fmax)
        edges = edges[edges[:, 1] > edges[:, 0]]
    sizing_tolerance = tolerance * (PEAK_SIZING_MARGIN if peak else 1.0)
    n_pilot = None  # with the peak rule, the check rows size the grid too: the first n_pilot rows are the pilots
    if peak and check_of is not None:
        pilots_of, checks_of, check_of = psd_of, check_of, None

        def psd_of(f):
            nonlocal n_pilot
            a = _as_batch(pilots_of(f), f.size)
            n_pilot = a.shape[0]
            return np.concatenate([a, _as_batch(checks_of(f), f.size)])

    f_ref = _reference_grid(fmin, fmax, reference_points, edges)
    p_ref = _as_batch(psd_of(f_ref), f_ref.size)
    ms_ref, band_ref = _mean_squares(f_ref, p_ref, edges, quadrature)
    scale = np.where(ms_ref > 0, ms_ref, np.inf)
    base = None if edges is None else np.maximum(band_ref, band_floor * ms_ref[:, None, :])
    base = None if base is None else np.where(base > 0, base, np.inf)

    n_peaks = 0
    makers = {}
    if placement in ("peaks", "auto"):
        rho, n_peaks = peak_density(f_ref, p_ref, ms_ref, tolerance, base_step=base_step, smooth_width=smooth_width)
        u_ref = np.log(f_ref)
        cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(u_ref))])
        brk = _breaks(fmin, fmax, edges)
        makers["peaks"] = lambda n: _placed_grid(u_ref, cum, n, brk)
    if placement in ("log", "auto"):
        makers["log"] = lambda n: np.geomspace(fmin, fmax, int(n))

    def errors(make, n):
        f = make(n)
        ms, band = _mean_squares(f, _as_batch(psd_of(f), f.size), edges, quadrature)
        # (a peak correction larger than the trapezoid sum: a mean square below 0, an error of 1)
        rows = np.max(np.abs(np.sqrt(np.maximum(ms, 0.0) / scale) - 1.0), axis=-1, initial=0.0)
        brows = np.zeros(rows.size) if edges is None else np.max(np.abs(band - band_ref) / base, axis=(1, 2),
                                                                 initial=0.0)
        return f, rows, brows

    def ok(e):
        return float(e[1].max(initial=0.0)) <= sizing_tolerance and (
            band_tolerance is None or float(e[2].max(initial=0.0)) <= band_tolerance)

    def passes(make, n):
        """(errors at n, n passes): with ``safety``, n + max(2, safety n) must pass too (the larger
        n's errors are not reported: the grid is n's)."""
        e = errors(make, n)
        if not ok(e) or not safety or n >= n_max:
            return e, ok(e)
        return e, ok(errors(make, min(n + max(2, int(safety * n)), n_max)))

    def search(make):
        """(errors of the smallest passing n, converged): bisection on n (the error falls with
        n, up to the phases of the peaks)."""
        lo, hi = MIN_POINTS, n_max
        e_hi, good = passes(make, hi)
        if not good:
            return e_hi, False
        e_lo, good = passes(make, lo)
        if good:
            return e_lo, True
        while hi - lo > 1:
            mid = (lo + hi) // 2
            e, good = passes(make, mid)
            if good:
                hi, e_hi = mid, e
            else:
                lo = mid
        return e_hi, True

    found = {name: search(make) for name, make in makers.items()}
    # "auto": the smaller passing grid (the first, "peaks", on a tie); none passing: the smaller error
    name = min(found, key=lambda k: (not found[k][1], found[k][0][0].size if found[k][1] else
                                     float(found[k][0][1].max(initial=0.0))))
    e, converged = found[name]
    check = np.zeros(0)
    if n_pilot is not None:  # the check rows sized the grid (peak rule): their errors are in-sample
        check = e[1][n_pilot:]
        e = (e[0], e[1][:n_pilot], e[2][:n_pilot])
    if check_of is not None:
        c_ref = _mean_squares(f_ref, _as_batch(check_of(f_ref), f_ref.size), None, quadrature)[0]
        c = _mean_squares(e[0], _as_batch(check_of(e[0]), e[0].size), None, quadrature)[0]
        check = np.max(np.abs(np.sqrt(c / np.where(c_ref > 0, c_ref, np.inf)) - 1.0), axis=-1, initial=0.0)
    return AdaptiveGrid(e[0], float(e[1].max(initial=0.0)), float(e[2].max(initial=0.0)), converged, e[1], e[2],
                        int(f_ref.size), name, n_peaks if name == "peaks" else 0, check)
