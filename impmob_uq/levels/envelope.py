"""Envelope a spectral statistic with a breakpoint spec (straight lines on log-log axes).

The problem (NASA-HDBK-7005 Sec. 5.3; Piersol's bounding procedures): given a statistic ``S(f)``
on a grid (e.g. a P95/50 PSD), find at most ``max_breakpoints`` breakpoints, joined by segments
whose slopes lie in ``[min_slope_db_oct, max_slope_db_oct]``, that are on or above ``S`` at every
grid frequency and add as little mean square (area above the statistic) as possible.

Method, in the log domain ``x = log2 f`` [oct], ``y = 10 log10 ASD`` [dB], where a spec is a
continuous piecewise-linear function:

0. *Rounded input*: the search sees the (smoothed) statistic and the grid frequencies rounded to
   ``input_bits`` significant bits (exact binary arithmetic), so that inputs differing in their
   last bits -- the nominal PSD computed with another BLAS, an adaptive grid placed by computed
   peaks -- give the same envelope bit for bit.
1. *Free-segment dynamic programming* on a decimated log grid of candidate breakpoints: for
   every pair of candidates the cheapest single line above the data (slopes on a 0.5 dB/oct
   lattice within the limits) gives a segment cost; a shortest-path DP picks the best partition
   into at most ``max_breakpoints - 1`` segments. This ignores continuity at the breakpoints.
2. *Levels for fixed breakpoints*: the lowest continuous levels are the convex program
   ``min sum_k area_k(y_k, y_k+1)`` subject to the linear constraints "line above every data
   point of its segment" (only the vertices of each segment's upper convex hull are needed) and
   the slope limits. A linear program (minimum integrated dB level, ``scipy.optimize.linprog``)
   gives a feasible start; SLSQP with the exact area and its analytic gradient finishes it.
3. *Local refinement* of each interior breakpoint between its neighbours (a bounded scalar
   search, re-solving step 2 for each trial; a move must gain more than round-off), then removal
   of breakpoints that do not pay for themselves. A refined breakpoint sits on the lattice
   ``k 2**-10`` oct or on a grid point: from the search's answer, descend over these candidates
   to a local minimum of the area; the candidates within ``1e-8`` (relative) of it tie and the
   middle of their run is kept. The bounded search's own answer follows its comparisons, which
   the last bits of step 2's sums decide (BLAS threads, memory alignment, the machine: the same
   input gave another envelope in another process for 15 of bus_bdf's 72), to anywhere within
   its tolerance; the candidate rule does not: step 2's area carries round-off of <= 3e-11
   (measured over 270 breakpoint sets), far below the tie.
4. *Rounding and exact feasibility*: interior breakpoint frequencies are rounded to
   ``frequency_digits`` significant digits and their levels re-solved; the spec is evaluated on
   the full grid with :meth:`BreakpointSpec.asd_at` and lifted uniformly (in dB) by the largest
   violation; its levels are rounded to ``level_digits`` significant digits, and raised one
   decimal step at a time where the rounded spec would fall below the statistic or a slope would
   leave the limits. The result is ``>=`` the statistic at every grid frequency in floating
   point, with slopes within the limits, and a table of round numbers.

All settings are one :class:`EnvelopeOptions`.
"""

from __future__ import annotations

import decimal
import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog, minimize, minimize_scalar
from scipy.special import exprel

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.levels.spec import BreakpointSpec, power_law_area
from impmob_uq.physics.spectral import rms

__all__ = ["EnvelopeOptions", "EnvelopeReport", "envelope_spec", "max_hold_smooth"]

_LN10_OVER_10 = math.log(10.0) / 10.0
_LN2 = math.log(2.0)
_SLOPE_MARGIN = 1e-6  # [dB/oct] kept inside the slope limits against solver round-off
_DROP_TOLERANCE = 1e-3  # a breakpoint is dropped if the mean square grows by less than this
_TIE = 1e-9  # relative difference of areas below which two choices tie (the first one wins)
_LATTICE = 2.0**-10  # [oct] refined breakpoints sit on k * _LATTICE (0.07 % in frequency)
_LATTICE_TIE = 1e-8  # candidates within this (relative) of the basin's minimum area tie (level solver round-off: <= 3e-11)
_LATTICE_WALK = 4  # candidate steps towards each end of the tie before bisecting that end


@dataclass(frozen=True)
class EnvelopeReport:
    """How good an envelope is.

    Attributes
    ----------
    n_breakpoints : int
        Breakpoints of the spec [-].
    max_abs_slope_db_oct : float
        Largest segment slope magnitude [dB/oct].
    statistic_grms : float
        Rms of the (unsmoothed) statistic, trapezoid rule on the grid [g] (or [N]).
    envelope_grms : float
        Exact rms of the envelope spec [g] (or [N]).
    excess_grms_ratio : float
        ``r - 1`` with ``r`` the rms of the envelope sampled on the grid over ``statistic_grms``,
        both by the trapezoid rule, so that it is >= 0 (the exact ``envelope_grms`` can be a
        hair below the statistic's trapezoid rms on convex log-log slopes) [-].
    excess_mean_square_ratio : float
        ``r**2 - 1``, the relative area above the statistic [-].
    lift_db : float
        Uniform lift applied at the end to make the envelope feasible on the full grid [dB].
    smoothing_octave : float or None
        Width of the max-hold band applied before enveloping [oct].
    """

    n_breakpoints: int
    max_abs_slope_db_oct: float
    statistic_grms: float
    envelope_grms: float
    excess_grms_ratio: float
    excess_mean_square_ratio: float
    lift_db: float
    smoothing_octave: float | None


@dataclass(frozen=True)
class EnvelopeOptions:
    """How a statistic is enveloped by a breakpoint spec (one set of settings for every envelope).

    Attributes
    ----------
    max_breakpoints : int
        Most breakpoints allowed (>= 2) [-].
    min_slope_db_oct, max_slope_db_oct : float
        Slope limits of every segment, ``min < max`` [dB/oct]; -25..+25 by default.
    smoothing_octave : float or None
        If given (> 0), envelope the max-hold of the statistic over bands this wide (1/6 octave
        is customary, NASA-HDBK-7005) [oct].
    n_candidates : int
        Candidate breakpoints of the decimated log grid used by the dynamic program (>= 2) [-].
    refine : bool
        Refine breakpoint positions (over the grid points) after the dynamic program.
    input_bits : int or None
        The search sees the (smoothed) statistic and the grid frequencies rounded to this many
        significant bits (20 bits: a relative step of 1e-6 to 2e-6), so that last-bit
        differences of the input (another BLAS, another machine, an adaptive grid) give the
        same envelope; the result still lies on or above the statistic itself on the grid
        itself. ``None`` searches the input as it is. 8 to 52.
    frequency_digits : int or None
        Interior breakpoint frequencies are rounded to this many significant decimal digits
        after the search, and the levels re-solved for them; ``None`` keeps them as found. 3 to 15.
    level_digits : int or None
        Breakpoint levels are rounded to this many significant decimal digits at the end, then
        raised by one decimal step where the rounded spec would fall below the statistic or a
        slope would leave the limits; ``None`` keeps them. 3 to 15.
    """

    max_breakpoints: int = 8
    min_slope_db_oct: float = -25.0
    max_slope_db_oct: float = 25.0
    smoothing_octave: float | None = None
    n_candidates: int = 48
    refine: bool = True
    input_bits: int | None = 20
    frequency_digits: int | None = 5
    level_digits: int | None = 5

    def __post_init__(self):
        def integer(name, low, high, optional=False):
            value = getattr(self, name)
            if optional and value is None:
                return
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not low <= value <= high:
                expected = f"an integer in [{low}, {high}]" + (" or None" if optional else "")
                raise InputError(f"{name}: {value!r}; expected {expected}")
            object.__setattr__(self, name, int(value))

        integer("max_breakpoints", 2, 1000)
        integer("n_candidates", 2, 100_000)
        integer("input_bits", 8, 52, optional=True)
        integer("frequency_digits", 3, 15, optional=True)
        integer("level_digits", 3, 15, optional=True)
        for name in ("min_slope_db_oct", "max_slope_db_oct"):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = float("nan")
            if isinstance(value, bool) or not math.isfinite(number):
                raise InputError(f"{name}: {value!r}; expected a finite slope [dB/oct]")
            object.__setattr__(self, name, number)
        if not self.min_slope_db_oct < self.max_slope_db_oct:
            raise InputError(f"min_slope_db_oct: {self.min_slope_db_oct!r}; expected < max_slope_db_oct = "
                             f"{self.max_slope_db_oct!r} [dB/oct]")
        smooth = self.smoothing_octave
        if smooth is not None:
            try:
                number = float(smooth)
            except (TypeError, ValueError):
                number = float("nan")
            if isinstance(smooth, bool) or not (math.isfinite(number) and number > 0):
                raise InputError(f"smoothing_octave: {smooth!r}; expected None or a band width > 0 [oct]")
            object.__setattr__(self, "smoothing_octave", number)
        if not isinstance(self.refine, (bool, np.bool_)):
            raise InputError(f"refine: {self.refine!r}; expected True or False")
        object.__setattr__(self, "refine", bool(self.refine))


def max_hold_smooth(f_hz, psd, band_octave=1.0 / 6.0):
    """Maximum of ``psd`` over a band ``band_octave`` wide centred (in octaves) on each frequency.

    Parameters
    ----------
    f_hz : array_like, shape (n,)
        Strictly increasing frequencies [Hz].
    psd : array_like, shape (n,)
        Spectral density [g^2/Hz].
    band_octave : float
        Band width [oct]; 1/6 octave is the usual smoothing before enveloping (NASA-HDBK-7005).

    Returns
    -------
    ndarray, shape (n,)
        Smoothed spectral density, ``>= psd`` everywhere [g^2/Hz].
    """
    f = np.asarray(f_hz, dtype=float)
    p = np.asarray(psd, dtype=float)
    if not band_octave > 0:
        raise InputError(f"band_octave must be > 0 [oct], got {band_octave}")
    half = 2.0 ** (0.5 * band_octave)
    lo = np.searchsorted(f, f / half, side="left")
    hi = np.searchsorted(f, f * half, side="right")
    return np.array([p[a:b].max() for a, b in zip(lo, hi)])


# --------------------------------------------------------------------------------------------
# step 2: levels for fixed breakpoint positions
# --------------------------------------------------------------------------------------------
def _upper_hull(x, y):
    """Indices of the upper convex hull of points sorted by x (monotone chain)."""
    hull = []
    for i in range(x.size):
        while len(hull) >= 2:
            o, a = hull[-2], hull[-1]
            cross = (x[a] - x[o]) * (y[i] - y[o]) - (y[a] - y[o]) * (x[i] - x[o])
            if cross >= 0:
                hull.pop()
            else:
                break
        hull.append(i)
    return hull


def _phi1(q):
    """Integral of t exp(q t) over [0, 1], stable near q = 0."""
    q = np.asarray(q, dtype=float)
    small = np.abs(q) < 1e-3
    qs = np.where(small, 1.0, q)
    big = (np.exp(qs) * (qs - 1.0) + 1.0) / qs**2
    return np.where(small, 0.5 + q / 3.0 + q**2 / 8.0, big)


class _Problem:
    """Data in the log domain and the level solver for given breakpoint positions."""

    def __init__(self, x, d, smin, smax):
        self.x, self.d = x, d
        self.smin, self.smax = smin + _SLOPE_MARGIN, smax - _SLOPE_MARGIN
        self._hulls = {}  # (lo, hi) grid index range -> indices of its upper hull
        self._solved = {}  # breakpoints (bytes) -> (levels, area) of solve()
        # reference area of the data (same normalisation as the objective)
        self.reference = float(
            power_law_area(2.0 ** x[:-1], 2.0 ** x[1:], 10.0 ** (d[:-1] / 10), 10.0 ** (d[1:] / 10)).sum()
        )

    def area(self, xb, y):
        """Area of the spec (breakpoints ``xb`` [oct], levels ``y`` [dB]) over the data's.

        :func:`~impmob_uq.levels.spec.power_law_area`'s arithmetic, operation for operation, for
        positive levels (always, from dB) without its general checks: the level solver calls
        this some 40 times per solve."""
        f = 2.0**xb
        p = 10.0 ** (y / 10.0)
        f1, p1, p2 = f[:-1], p[:-1], p[1:]
        if not (np.all(p1 > 0) and np.all(p2 > 0)):  # an underflow: the general function
            return float(power_law_area(f1, f[1:], p1, p2).sum()) / self.reference
        with np.errstate(divide="ignore", invalid="ignore"):
            log_f = np.log(f[1:] / f1)
            return float((p1 * f1 * log_f * exprel(np.log(p2 / p1) + log_f)).sum()) / self.reference

    def area_grad(self, xb, y):
        f = 2.0**xb
        a = y * _LN10_OVER_10
        big_l = (xb[1:] - xb[:-1]) * _LN2
        q = a[1:] - a[:-1] + big_l
        scale = np.exp(a[:-1] + np.log(f[:-1])) * big_l
        phi0 = np.where(np.abs(q) < 1e-12, 1.0, np.expm1(q) / np.where(q == 0, 1.0, q))
        phi1 = _phi1(q)
        grad = np.zeros_like(y)
        grad[:-1] += scale * (phi0 - phi1)
        grad[1:] += scale * phi1
        return grad * _LN10_OVER_10 / self.reference

    def constraints(self, xb):
        """G y >= h: every hull vertex of each segment under its line; slope limits.

        A segment's hull depends only on the grid points it spans, so it is computed once per
        index range (the refinement moves one breakpoint at a time: the other segments repeat)."""
        x, d = self.x, self.d
        n_levels = xb.size
        seg, ts, rhs = [], [], []
        for k in range(n_levels - 1):
            lo = int(np.searchsorted(x, xb[k], side="left"))
            hi = int(np.searchsorted(x, xb[k + 1], side="right"))
            if hi <= lo:
                continue
            hull = self._hulls.get((lo, hi))
            if hull is None:
                hull = self._hulls[(lo, hi)] = lo + np.asarray(_upper_hull(x[lo:hi], d[lo:hi]), dtype=int)
            seg.append(np.full(hull.size, k))
            ts.append((x[hull] - xb[k]) / (xb[k + 1] - xb[k]))
            rhs.append(d[hull])
        k_hull = np.concatenate(seg) if seg else np.zeros(0, dtype=int)
        t = np.concatenate(ts) if ts else np.zeros(0)
        n_hull, n_seg = k_hull.size, n_levels - 1
        g = np.zeros((n_hull + 2 * n_seg, n_levels))
        rows = np.arange(n_hull)
        g[rows, k_hull] = 1.0 - t
        g[rows, k_hull + 1] = t
        inv = 1.0 / np.diff(xb)
        k = np.arange(n_seg)
        up, down = n_hull + 2 * k, n_hull + 2 * k + 1
        g[up, k], g[up, k + 1] = inv, -inv  # -slope >= -smax
        g[down, k], g[down, k + 1] = -inv, inv  # slope >= smin
        h = np.concatenate(rhs + [np.tile([-self.smax, self.smin], n_seg)])
        return g, h

    def solve(self, xb):
        """Lowest continuous levels [dB] above the data for breakpoints ``xb`` [oct]; (y, area).

        Remembered per breakpoint set: the refinement's second sweep repeats the searches of
        breakpoints whose neighbours did not move (the same trials), and each kept position
        was a trial already."""
        key = np.asarray(xb, dtype=float).tobytes()
        hit = self._solved.get(key)
        if hit is None:
            hit = self._solved[key] = self._solve(xb)
        return hit[0].copy(), hit[1]

    def _solve(self, xb):
        g, h = self.constraints(xb)
        # linear program: minimum integral of the dB level over log f (trapezoid weights)
        dx = np.diff(xb)
        weights = np.zeros(xb.size)
        weights[:-1] += 0.5 * dx
        weights[1:] += 0.5 * dx
        lp = linprog(weights, A_ub=-g, b_ub=-h, bounds=[(None, None)] * xb.size, method="highs")
        if lp.status != 0:  # cannot happen for a consistent problem; fall back to a flat line
            y0 = np.full(xb.size, self.d.max() + 1.0)
        else:
            y0 = lp.x
        best_y, best_area = y0, self.area(xb, y0)
        result = minimize(
            lambda y: self.area(xb, y),
            y0,
            jac=lambda y: self.area_grad(xb, y),
            method="SLSQP",
            constraints=[{"type": "ineq", "fun": lambda y: g @ y - h, "jac": lambda y: g}],
            options={"maxiter": 200, "ftol": 1e-10},
        )
        y1 = result.x
        if np.all(g @ y1 - h >= -1e-7):
            y1 = y1 + max(0.0, float(np.max(h - g @ y1)))  # uniform lift keeps slopes
            area1 = self.area(xb, y1)
            if area1 < best_area:
                best_y, best_area = y1, area1
        return best_y, best_area


# --------------------------------------------------------------------------------------------
# step 1: free-segment dynamic programming
# --------------------------------------------------------------------------------------------
def _dp_breakpoints(x, d, cand, n_segments, smin, smax):
    """Candidate indices (into x) of the best partition into <= n_segments free segments."""
    slopes = np.linspace(smin, smax, max(2, int(math.ceil((smax - smin) / 0.5)) + 1))
    intercepts = d[None, :] - slopes[:, None] * x[None, :]  # (ns, n): line through each point
    m = cand.size
    block = np.maximum.reduceat(intercepts, cand[:-1], axis=1)  # (ns, m-1), [cand_c, cand_c+1)
    at_cand = intercepts[:, cand]  # (ns, m)
    cost = np.full((m, m), np.inf)
    xc = x[cand]
    fc = 2.0**xc
    for i in range(m - 1):  # lines too steep for the data range may overflow: inf, never chosen
        running = np.maximum.accumulate(block[:, i:], axis=1)  # intervals i..j-1, j = i+1..m-1
        b = np.maximum(running, at_cand[:, i + 1 :])  # include the end point
        y1 = b + slopes[:, None] * xc[i]
        y2 = b + slopes[:, None] * xc[None, i + 1 :]
        with np.errstate(over="ignore", invalid="ignore"):
            area = power_law_area(fc[i], fc[None, i + 1 :], 10.0 ** (y1 / 10), 10.0 ** (y2 / 10))
        area = np.where(np.isnan(area), np.inf, area)
        cost[i, i + 1 :] = area.min(axis=0)
    n_segments = min(n_segments, m - 1)
    best = np.full((n_segments + 1, m), np.inf)
    parent = np.zeros((n_segments + 1, m), dtype=int)
    best[0, 0] = 0.0
    for k in range(1, n_segments + 1):
        total = best[k - 1][:, None] + cost  # (i, j)
        parent[k] = np.argmin(total, axis=0)
        best[k] = total[parent[k], np.arange(m)]
    # fewest segments among those within _TIE of the cheapest: a partition with more segments
    # must pay for itself by more than round-off, or the choice follows the input's last bits
    totals = best[:, m - 1]
    k = int(np.flatnonzero(totals <= totals.min() * (1.0 + _TIE))[0])
    path = [m - 1]
    while k > 0:
        path.append(parent[k, path[-1]])
        k -= 1
    return cand[np.array(path[::-1])]


def _lattice_min(area_at, x0, lo, hi, grid):
    """The breakpoint position [oct] that the refinement keeps: a lattice point ``k * _LATTICE``
    or a (searched) grid point ``grid`` in ``[lo, hi]``.

    From the candidate nearest ``x0`` (the bounded search's answer), descend to a local minimum
    of ``area_at`` over the candidates; those around it whose area is within ``_LATTICE_TIE``
    (relative) of that minimum tie, and the middle of their run is kept (its ends found by a few
    steps, then by bisection where the area is flat, as it is for a breakpoint on a straight
    stretch of the spec). The grid points are candidates because the area often has a kink
    there (a breakpoint on a peak's vertex). The choice follows the shape of the area, not its
    round-off (<= 3e-11 in the level solver, measured), where the bounded search's own answer
    moves by up to its tolerance (2e-3 oct) under any change of the last bits. ``(x, area)``, or None when no candidate lies in ``[lo, hi]``.
    """
    lattice = np.arange(math.ceil(lo / _LATTICE), math.floor(hi / _LATTICE) + 1) * _LATTICE
    cand = np.unique(np.concatenate([lattice, grid[(grid >= lo) & (grid <= hi)]]))
    if cand.size == 0:
        return None
    values = {}

    def value(j):
        if j not in values:
            values[j] = area_at(float(cand[j]))
        return values[j]

    last = cand.size - 1
    k = int(np.clip(np.searchsorted(cand, x0), 1, max(last, 1))) if cand.size > 1 else 0
    if k > 0 and x0 - cand[k - 1] <= cand[k] - x0:
        k -= 1
    while True:
        moves = [j for j in (k - 1, k + 1) if 0 <= j <= last]
        j = min(moves, key=value) if moves else k
        if not value(j) < value(k):
            break
        k = j
    threshold = value(k) * (1.0 + _LATTICE_TIE)

    def edge(step, bound):
        """Last candidate from k towards ``bound`` (step -1 or +1) within the tie."""
        j = k
        for _ in range(_LATTICE_WALK):  # a narrow basin: a step or two
            if j == bound or not value(j + step) <= threshold:
                return j
            j += step
        if value(bound) <= threshold:  # a flat one: bisect its edge
            return bound
        outside = bound
        while abs(outside - j) > 1:
            mid = (outside + j) // 2
            if value(mid) <= threshold:
                j = mid
            else:
                outside = mid
        return j

    left, right = edge(-1, 0), edge(+1, last)
    middle = (left + right) // 2
    if not value(middle) <= threshold:  # a run with a hump inside (not seen): its lower end
        middle = left
    return float(cand[middle]), value(middle)


def _refine(problem, xb, y, area, sweeps=2):
    """Coordinate-wise bounded (Brent) search of each interior breakpoint position [oct] between
    its neighbours, settled on the lattice ``k * _LATTICE`` or a grid point
    (:func:`_lattice_min`); a move must lower the area by more than ``_TIE`` (relative).

    Deterministic for a given input, and insensitive to round-off: the search sees the grid and
    the statistic rounded to ``input_bits`` (see :func:`envelope_spec`), and the position kept
    is a lattice point chosen by a rule with a tolerance far above the level solver's round-off
    (Brent's own answer depends on the path its comparisons take, which the last bits of any
    sum decide). (A lattice search over the grid points, tried instead of Brent, was 5-8 %
    worse in grms on smoothed statistics.)
    """
    xb = xb.copy()
    for _sweep in range(sweeps):
        improved = False
        for k in range(1, xb.size - 1):
            lo, hi = xb[k - 1], xb[k + 1]
            gap = 1e-3 * (hi - lo)

            def trial(xk, k=k):
                xt = xb.copy()
                xt[k] = xk
                return problem.solve(xt)[1]

            res = minimize_scalar(trial, bounds=(lo + gap, hi - gap), method="bounded", options={"xatol": 2e-3})
            kept = _lattice_min(trial, res.x, lo + gap, hi - gap, problem.x)
            if kept is not None and kept[1] < area * (1.0 - _TIE):
                xb[k] = kept[0]
                y, area = problem.solve(xb)
                improved = True
        if not improved:
            break
    return xb, y, area


# --------------------------------------------------------------------------------------------
# quantization: the same envelope for last-bit differences of the input
# --------------------------------------------------------------------------------------------
def _round_bits(values, bits):
    """``values`` (> 0) rounded to the nearest number of ``bits`` significant bits: exact binary
    arithmetic, so the result is the same on every machine."""
    mantissa, exponent = np.frexp(values)  # values = mantissa 2**exponent, mantissa in [0.5, 1)
    return np.ldexp(np.rint(np.ldexp(mantissa, bits)), exponent - bits)


def _search_grid(f, d, bits):
    """The grid the search sees, ``x = log2 f`` [oct] with ``f`` rounded to ``bits`` significant
    bits (as the statistic: an adaptive grid placed by computed peaks differs in its last bits
    from one run or machine to another), and the data ``d`` [dB] on it; frequencies that round
    to the same number are merged (their largest level kept)."""
    x = np.log2(f if bits is None else _round_bits(f, bits))
    if np.all(np.diff(x) > 0):
        return x, d
    merged, where = np.unique(x, return_inverse=True)
    top = np.full(merged.size, -np.inf)
    np.maximum.at(top, where, d)
    return merged, top


def _decimal(value, digits, rounding=decimal.ROUND_HALF_EVEN):
    """``value`` to ``digits`` significant decimal digits (exact decimal arithmetic), a float."""
    return float(decimal.Context(prec=digits, rounding=rounding).create_decimal(float(value)))


def _decimal_up(value, digits):
    """The next ``digits``-digit decimal above ``value`` (a ``digits``-digit decimal), a float."""
    context = decimal.Context(prec=digits)
    return float(context.create_decimal(float(value)).next_plus(context))


def _round_frequencies(freqs, digits):
    """Interior breakpoints to ``digits`` significant digits (ends kept), strictly increasing."""
    out = [freqs[0]]
    for v in (_decimal(v, digits) for v in freqs[1:-1]):
        if out[-1] < v < freqs[-1]:
            out.append(v)
    return np.array(out + [freqs[-1]])


def _rounded_levels(spec, f, target, digits, smin, smax):
    """``spec`` with levels of ``digits`` significant digits, on or above ``target`` at every
    grid frequency ``f`` and with slopes in ``[smin, smax]``.

    The levels are rounded to the nearest ``digits``-digit decimal; a level is then raised by one
    decimal step at a time where the spec falls below the target (both ends of the segment) or a
    slope leaves the limits (the lower end). Levels only go up from there, so this settles within
    a few steps; None if it does not.
    """
    freqs = spec.frequency_hz
    p = [_decimal(v, digits) for v in spec.asd]
    octaves = np.log2(freqs[1:] / freqs[:-1])
    for _ in range(20 * len(p) + 20):
        slopes = 10.0 * np.log10(np.asarray(p[1:]) / np.asarray(p[:-1])) / octaves
        steep = np.flatnonzero((slopes > smax) | (slopes < smin))
        if steep.size:
            k = int(steep[0])
            low = k if slopes[k] > smax else k + 1  # rising too fast: the left end; falling: the right
            p[low] = _decimal_up(p[low], digits)
            continue
        candidate = BreakpointSpec(freqs, p, unit=spec.unit, name=spec.name)
        below = f[candidate.asd_at(f) < target]
        if below.size == 0:
            return candidate
        for k in np.unique(np.clip(np.searchsorted(freqs, below, side="right") - 1, 0, len(p) - 2)):
            p[k], p[k + 1] = _decimal_up(p[k], digits), _decimal_up(p[k + 1], digits)
    return None  # pragma: no cover - levels only go up by >= 10**(1 - digits) per step


def _lift_to_feasible(spec, f, target):
    """``spec`` lifted uniformly (in dB) until ``spec.asd_at(f) >= target``; (spec, lift)."""
    lift = 1.0
    for _ in range(10):
        on_grid = spec.asd_at(f)
        if np.all(on_grid >= target):
            return spec, lift
        ratio = float(np.max(target / on_grid))
        factor = max(ratio, 1.0) * (1.0 + 4.0 * np.finfo(float).eps)
        lift *= factor
        spec = BreakpointSpec(spec.frequency_hz, spec.asd * factor, unit=spec.unit, name=spec.name)
    raise RuntimeError("envelope could not be made feasible")  # pragma: no cover


# --------------------------------------------------------------------------------------------
# public entry point
# --------------------------------------------------------------------------------------------
def envelope_spec(f_hz, statistic, envelope: EnvelopeOptions | None = None, *, unit="g^2/Hz", name="envelope"):
    """Breakpoint spec on or above a spectral statistic with minimum excess mean square.

    Parameters
    ----------
    f_hz : array_like, shape (n,)
        Strictly increasing positive frequencies [Hz]; the spec spans ``f_hz[0]..f_hz[-1]``.
    statistic : array_like, shape (n,)
        Positive spectral density to envelope (e.g. a P95/50 PSD) [g^2/Hz] (or [N^2/Hz]).
    envelope : EnvelopeOptions, optional
        Breakpoints, slope limits, smoothing, search and rounding settings (defaults if None).
    unit, name : str
        Passed to the returned :class:`BreakpointSpec`.

    Returns
    -------
    spec : BreakpointSpec
        The envelope; ``spec.asd_at(f_hz) >= statistic`` at every grid frequency.
    report : EnvelopeReport
        Excess rms, slopes, breakpoint count and the final feasibility lift.

    Notes
    -----
    Reproducibility: the search sees the statistic and the grid rounded to
    ``envelope.input_bits`` significant bits, so inputs that differ in their last bits give the
    bit-identical envelope (unless a value sits within that difference of a rounding step: with
    20 bits, a relative difference ``delta`` crosses one with probability ``~6e5 delta`` per
    value, 6e-7 at 1e-12), refined breakpoints are lattice points chosen with a tolerance far
    above round-off (step 3), and the breakpoint frequencies and levels found are rounded to
    ``frequency_digits`` and ``level_digits`` significant digits. Ties in the dynamic
    program and in the removal of breakpoints go to the lowest index.
    """
    opts = EnvelopeOptions() if envelope is None else envelope
    if not isinstance(opts, EnvelopeOptions):
        raise InputError(f"envelope: {envelope!r}; expected an EnvelopeOptions")
    f = np.asarray(f_hz, dtype=float)
    s = np.asarray(statistic, dtype=float)
    if f.ndim != 1 or s.shape != f.shape:
        raise ShapeError(f"f_hz and statistic must be 1-D of equal length, got {f.shape} and {s.shape}")
    if f.size < 2:
        raise InputError(f"f_hz must hold at least 2 frequencies, got {f.size}")
    if not np.all(np.isfinite(f)) or np.any(f <= 0) or np.any(np.diff(f) <= 0):
        raise InputError("f_hz must be finite, positive and strictly increasing [Hz]")
    if not np.all(np.isfinite(s)) or np.any(s <= 0):
        raise InputError(
            f"statistic must be finite and > 0 to be enveloped on log axes, got minimum {np.min(s)}"
        )
    smin, smax = opts.min_slope_db_oct, opts.max_slope_db_oct

    target = s if opts.smoothing_octave is None else max_hold_smooth(f, s, opts.smoothing_octave)
    # the search sees the target rounded to input_bits bits; feasibility is against the target
    searched = target if opts.input_bits is None else _round_bits(target, opts.input_bits)
    reference_db = 10.0 * np.log10(searched.max())
    x, d = _search_grid(f, 10.0 * np.log10(searched) - reference_db, opts.input_bits)  # peak at 0 dB
    problem = _Problem(x, d, smin, smax)

    # 1. candidates and dynamic program
    wanted = np.linspace(x[0], x[-1], opts.n_candidates)
    cand = np.unique(np.clip(np.searchsorted(x, wanted), 0, x.size - 1))
    cand = np.unique(np.concatenate([[0], cand, [x.size - 1]]))
    chosen = _dp_breakpoints(x, d, cand, opts.max_breakpoints - 1, smin, smax)
    xb = x[chosen].copy()
    y, area = problem.solve(xb)

    # 3. continuous refinement of the interior breakpoint frequencies, then removal of
    #    breakpoints that do not pay for themselves (< 0.1 % of the mean square), re-refined
    if opts.refine:
        xb, y, area = _refine(problem, xb, y, area)
    dropped = False
    while xb.size > 2:
        trials = [(*problem.solve(np.delete(xb, k)), k) for k in range(1, xb.size - 1)]
        cheapest = min(t[1] for t in trials)
        yt, at, k = next(t for t in trials if t[1] <= cheapest * (1.0 + _TIE))  # ties: the first
        if at > area * (1.0 + _DROP_TOLERANCE):
            break
        xb, y, area = np.delete(xb, k), yt, at
        dropped = True
    if opts.refine and dropped:
        xb, y, area = _refine(problem, xb, y, area)

    # 4. rounded breakpoint frequencies (levels re-solved for them), exact feasibility on the
    #    full grid (the searched target, then the target itself), rounded levels
    freqs = 2.0**xb
    freqs[0], freqs[-1] = f[0], f[-1]
    if opts.frequency_digits is not None:
        rounded = _round_frequencies(freqs, opts.frequency_digits)
        if rounded.size != freqs.size or np.any(rounded != freqs):
            freqs = rounded
            y, area = problem.solve(np.log2(freqs))
    spec = BreakpointSpec(freqs, 10.0 ** ((y + reference_db) / 10.0), unit=unit, name=name)
    spec, lift = _lift_to_feasible(spec, f, searched)
    final = None
    if opts.level_digits is not None:
        final = _rounded_levels(spec, f, target, opts.level_digits, smin, smax)
    if final is None:
        final, more = _lift_to_feasible(spec, f, target)
        lift *= more
    spec = final

    statistic_grms = float(rms(f, s))
    ratio = float(rms(f, spec.asd_at(f))) / statistic_grms  # both on the grid, one rule: >= 1
    slopes = spec.slopes_db_per_octave()
    report = EnvelopeReport(
        n_breakpoints=int(spec.frequency_hz.size),
        max_abs_slope_db_oct=float(np.max(np.abs(slopes))),
        statistic_grms=statistic_grms,
        envelope_grms=spec.grms(),
        excess_grms_ratio=ratio - 1.0,
        excess_mean_square_ratio=ratio**2 - 1.0,
        lift_db=10.0 * math.log10(lift),
        smoothing_octave=opts.smoothing_octave,
    )
    return spec, report
