"""Compiled twin of the peak-corrected trapezoid rule's corrections, with numba (extra ``fast``).

:func:`impmob_uq.physics.spectral.peak_corrections` builds, per block of rows, arrays over every
sampled maximum and every point of its window; this kernel does the same arithmetic per row
(one sample and channel) in scalar loops: the sampled maxima, the five- and three-point fits and
their acceptance, the window's model sums, the Euler-Maclaurin end terms and the band partials,
with no temporaries beyond a few per-row scalars. It gives the numpy twin's numbers (the tests check
1e-12 agreement relative to the mean square); every number of a row depends on that row only.

The five-point least squares is solved here, as in the numpy twin, by an ``L D L^T`` factorization
of its normal equations written out in the same order (:func:`_ldl4`), so the two agree to
rounding.

Import fails without numba; :mod:`~impmob_uq.physics.spectral` then uses numpy.
"""

import cmath
import math

import numba
import numpy as np

from impmob_uq.physics import peak_pair
from impmob_uq.physics.peak_pair import PAIR_GAP

_OPTS = {"cache": True, "fastmath": False, "boundscheck": False, "error_model": "numpy"}


@numba.njit(**_OPTS)
def _antiderivative(t, c, w):
    """An antiderivative of the model at ``t``, ``w = sqrt(z)`` (the numpy twin's ``_pole_antiderivative``)."""
    return (c * (cmath.log(t - w) - cmath.log(t + w)) / w).real


@numba.njit(**_OPTS)
def _slope(f, c, z):
    d = f * f - z
    return (-4.0 * f * c / (d * d)).real


@numba.njit(**_OPTS)
def _value(f, cr, ci, zr, zi):
    d = f * f - zr
    return 2.0 * (cr * d - ci * zi) / (d * d + zi * zi)


@numba.njit(**_OPTS)
def _finite_c(z):
    return math.isfinite(z.real) and math.isfinite(z.imag)


@numba.njit(**_OPTS)
def _fit5(f, x, q, i, tol, resolved_steps):
    """The five-point least-squares model ``(ok, c, z)`` of the sampled maximum at ``i``."""
    n = f.size
    if not (2 <= i <= n - 3):
        return False, 0j, 0j
    xc = x[i]
    # the normal equations of the design rows (1, s, -y s, -y | y s**2), summed point by point
    # (the numpy twin's order)
    a00 = a01 = a02 = a03 = a04 = a11 = a12 = a13 = a14 = a22 = a23 = a24 = a33 = a34 = 0.0
    for k in range(5):
        sv = (x[i - 2 + k] - xc) / xc
        yk = q[i - 2 + k]
        b0, b1, b2, b3, b4 = 1.0, sv, -yk * sv, -yk, yk * sv * sv
        a00 += b0 * b0
        a01 += b0 * b1
        a02 += b0 * b2
        a03 += b0 * b3
        a04 += b0 * b4
        a11 += b1 * b1
        a12 += b1 * b2
        a13 += b1 * b3
        a14 += b1 * b4
        a22 += b2 * b2
        a23 += b2 * b3
        a24 += b2 * b4
        a33 += b3 * b3
        a34 += b3 * b4
    ok, n0, n1, d1, d0 = _ldl4(a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, a04, a14, a24, a34)
    if not ok:
        return False, 0j, 0j
    disc = d0 - 0.25 * d1 * d1
    zs = complex(-0.5 * d1, math.sqrt(abs(disc)))
    z5 = xc * (1.0 + zs)
    if not ((disc > 0) and (z5.real > 0)):
        return False, 0j, 0j
    c5 = xc * (n0 + n1 * zs) / (zs - zs.conjugate())
    if not _accept(f, i, c5, z5, resolved_steps):  # before the residuals: the cheaper test first
        return False, 0j, 0j
    for k in range(5):
        sv = (x[i - 2 + k] - xc) / xc
        model5 = (n0 + n1 * sv) / (sv * sv + d1 * sv + d0)
        if not (abs(model5 / q[i - 2 + k] - 1.0) < tol):
            return False, 0j, 0j
    return True, c5, z5


@numba.njit(**_OPTS)
def _ldl4(a00, a01, a02, a03, a11, a12, a13, a22, a23, a33, b0, b1, b2, b3):
    """``(ok, u0..u3)``: the solution of the symmetric 4 x 4 system ``A u = b`` by ``L D L^T``
    (the numpy twin's :func:`impmob_uq.physics.spectral._ldl4`, the same operations in the same
    order); ``ok`` False unless every pivot is positive and finite (A positive definite)."""
    fin = math.isfinite(a00) and math.isfinite(a01) and math.isfinite(a02) and math.isfinite(a03) \
        and math.isfinite(a11) and math.isfinite(a12) and math.isfinite(a13) and math.isfinite(a22) \
        and math.isfinite(a23) and math.isfinite(a33)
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
    ok = fin and d0 > 0 and d1 > 0 and d2 > 0 and d3 > 0 and math.isfinite(d0 * d1 * d2 * d3)
    y0 = b0
    y1 = b1 - l10 * y0
    y2 = b2 - l20 * y0 - l21 * y1
    y3 = b3 - l30 * y0 - l31 * y1 - l32 * y2
    u3 = y3 / d3
    u2 = y2 / d2 - l32 * u3
    u1 = y1 / d1 - l21 * u2 - l31 * u3
    u0 = y0 / d0 - l10 * u1 - l20 * u2 - l30 * u3
    return ok, u0, u1, u2, u3


@numba.njit(**_OPTS)
def _fit3(f, x, q, i, tol, resolved_steps):
    """The three-point model ``(ok, c, z)`` of the sampled maximum at ``i``: ``L = (1 / curv) / ((x - x0)**2 + g**2)``, ``c = -i / (2 g curv)``."""
    n = f.size
    t = min(max(i, 1), n - 2)
    x_0, x_1, x_2 = x[t - 1], x[t], x[t + 1]
    y_0, y_1, y_2 = 1.0 / q[t - 1], 1.0 / q[t], 1.0 / q[t + 1]
    s0 = (y_1 - y_0) / (x_1 - x_0)
    s1 = (y_2 - y_1) / (x_2 - x_1)
    curv = (s1 - s0) / (x_2 - x_0)
    slope = s0 + curv * (x_1 - x_0)
    x0 = x_1 - slope / (2.0 * curv)
    floor = y_1 - slope * slope / (4.0 * curv)
    g = math.sqrt(abs(floor / curv))
    if not ((curv > 0) and (floor > 0) and (x0 > 0) and math.isfinite(curv) and math.isfinite(floor)
            and math.isfinite(x0)):
        return False, 0j, 0j
    ci = -(1.0 / curv) / (2.0 * g)
    c3, z3 = complex(0.0, ci), complex(x0, g)
    if not _accept(f, i, c3, z3, resolved_steps):
        return False, 0j, 0j
    for dk in (-2, 2):
        j = t + dk
        if 0 <= j < n:
            d = x[j] - x0
            model = 2.0 * (-ci * g) / (d * d + g * g)
            if not (abs(model / q[j] - 1.0) < tol):
                return False, 0j, 0j
    return True, c3, z3


@numba.njit(**_OPTS)
def _accept(f, i, c, z, resolved_steps):
    """A fitted pole brackets the sampled maximum at ``i`` and is not resolved."""
    n = f.size
    lo_f = f[0] - 2.0 * (f[1] - f[0]) if i == 0 else f[i - 1]
    hi_f = f[n - 1] + 2.0 * (f[n - 1] - f[n - 2]) if i == n - 1 else f[i + 1]
    step = 0.5 * (f[min(i + 1, n - 1)] - f[max(i - 1, 0)])
    r = math.sqrt(abs(z.real))
    return (r > lo_f) and (r < hi_f) and _finite_c(c) and _finite_c(z) and (z.imag / (2.0 * r) < resolved_steps * step)


@numba.njit(**_OPTS)
def _fit(f, x, q, i, tol, resolved_steps):
    """The model ``(ok, c, z)`` of the sampled maximum at ``i`` of row ``q``: the five-point fit
    where it holds, else the three-point one (the numpy twin's ``_fit_peaks``)."""
    ok, c, z = _fit5(f, x, q, i, tol, resolved_steps)
    if ok:
        return True, c, z
    return _fit3(f, x, q, i, tol, resolved_steps)


#: the two-mode fit of close maxima (:func:`impmob_uq.physics.peak_pair.fit_pair`), the numpy twin's source compiled
_fit_pair = numba.njit(**_OPTS)(peak_pair.fit_pair)


@numba.njit(**_OPTS)
def peak_corrections_rows(f, q, edge_k, edge_tau, edge_f, tol, resolved_steps, window_half_widths,
                          window_intervals, tail_terms, end_terms, total, band_edge):
    """Corrections of the rows ``q[a, :, b]`` ((A, n, B), any strides) on the grid ``f`` (n,),
    written into ``total`` (A, B) and, per band edge, ``band_edge`` (A, B, E): the correction
    from ``f[0]`` to edge e, whose interval is ``edge_k[e]`` at fraction ``edge_tau[e]`` (E may
    be 0)."""
    n_a, n, n_b = q.shape
    x = f * f
    half = window_intervals
    cum = np.empty(2 * half + 2)
    val = np.empty(2 * half + 2)
    row = np.empty(n)
    mx = np.empty(n, dtype=np.int64)
    mk = np.empty(n, dtype=np.bool_)
    mc = np.empty(n, dtype=np.complex128)
    mz = np.empty(n, dtype=np.complex128)
    mp = np.empty(n, dtype=np.bool_)
    mk2 = np.empty(n, dtype=np.bool_)
    mc2 = np.empty(n, dtype=np.complex128)
    mz2 = np.empty(n, dtype=np.complex128)
    for ra in range(n_a):
        for rb in range(n_b):
            _row(f, x, q, ra, rb, row, edge_k, edge_tau, edge_f, tol, resolved_steps, window_half_widths,
                 half, tail_terms, end_terms, total, band_edge, cum, val, mx, mk, mc, mz, mp, mk2, mc2, mz2)


@numba.njit(**_OPTS)
def _row(f, x, q, ra, rb, row, edge_k, edge_tau, edge_f, tol, resolved_steps, window_half_widths,
         half, tail_terms, end_terms, total, band_edge, cum, val, mx, mk, mc, mz, mp, mk2, mc2, mz2):
    """The corrections of row ``q[ra, :, rb]`` (copied into ``row``); ``cum`` and ``val`` are
    scratch of ``2 half + 2``, ``mx``, ``mk``, ``mc``, ``mz``, ``mp``, ``mk2``, ``mc2``, ``mz2`` of n (the
    maxima, their models, in a pair, a second mode under one maximum)."""
    n = f.size
    n_edges = edge_k.size
    for i in range(n):
        row[i] = q[ra, i, rb]
    total[ra, rb] = 0.0
    for e in range(n_edges):
        band_edge[ra, rb, e] = 0.0
    if n < 3:
        return
    # the sampled maxima in order, their single fits, then the pairs (the numpy twin's _fit_pairs)
    n_max = 0
    for i in range(n):
        qi = row[i]
        if not (qi > 0):
            continue
        if i == 0:
            is_max = not (row[1] > row[0])
        elif i == n - 1:
            is_max = row[n - 1] > row[n - 2]
        else:
            is_max = (row[i] > row[i - 1]) and not (row[i + 1] > row[i])
        if not is_max:
            continue
        ok, c, z = _fit(f, x, row, i, tol, resolved_steps)
        mx[n_max] = i
        mk[n_max] = ok
        mc[n_max] = c
        mz[n_max] = z
        mp[n_max] = False
        mk2[n_max] = False
        n_max += 1
    taken = -1
    for k in range(n_max - 1):
        gap = mx[k + 1] - mx[k]
        if k <= taken or gap < 2 or gap > PAIR_GAP or (mk[k] and mk[k + 1]):
            continue
        ok, keep_i, c_i, z_i, keep_j, c_j, z_j = _fit_pair(f, x, row, mx[k], mx[k + 1], tol, resolved_steps)
        if ok:
            mk[k], mc[k], mz[k] = keep_i, c_i, z_i
            mk[k + 1], mc[k + 1], mz[k + 1] = keep_j, c_j, z_j
            mp[k] = mp[k + 1] = True
            taken = k + 1
    for k in range(n_max):  # two modes under one maximum
        if mk[k] or mp[k]:
            continue
        ok, keep_i, c_i, z_i, keep_j, c_j, z_j = _fit_pair(f, x, row, mx[k], mx[k], tol, resolved_steps)
        if ok:
            mk[k], mc[k], mz[k] = keep_i, c_i, z_i
            mk2[k], mc2[k], mz2[k] = keep_j, c_j, z_j
    # the remainder at the grid's three end points: the PSD less the models whose run reaches that end
    ra0, ra1, ra2 = row[0], row[1], row[2]
    rb0, rb1, rb2 = row[n - 3], row[n - 2], row[n - 1]
    for mm in range(2 * n_max):  # each maximum's model, then its second mode's
        m = mm // 2
        if mm % 2 == 0:
            if not mk[m]:
                continue
            c = mc[m]
            z = mz[m]
        else:
            if not mk2[m]:
                continue
            c = mc2[m]
            z = mz2[m]
        i = mx[m]
        cr, ci, zr, zi = c.real, c.imag, z.real, z.imag
        f0 = math.sqrt(zr)
        reach = window_half_widths * (zi / (2.0 * f0))
        # the run of intervals j0..j1 (global indices) within the window
        j0 = -1
        j1 = -2
        lo = max(i - half, 0)
        hi = min(i + half, n - 1)  # last point
        for k in range(lo, hi):
            if f[k] >= f0 - reach and f[k + 1] <= f0 + reach:
                if j0 < 0:
                    j0 = k
                j1 = k
        if j0 < 0:
            continue
        if j0 == 0:
            ra0 -= _value(f[0], cr, ci, zr, zi)
            ra1 -= _value(f[1], cr, ci, zr, zi)
            ra2 -= _value(f[2], cr, ci, zr, zi)
        if j1 + 1 == n - 1:
            rb0 -= _value(f[n - 3], cr, ci, zr, zi)
            rb1 -= _value(f[n - 2], cr, ci, zr, zi)
            rb2 -= _value(f[n - 1], cr, ci, zr, zi)
        # the model on the run's points, then its trapezoid sums, cumulative and in order:
        # cum[k - j0] over the intervals j0..k-1
        for k in range(j0, j1 + 2):
            val[k - j0] = _value(f[k], cr, ci, zr, zi)
        cum[0] = 0.0
        for k in range(j0, j1 + 1):
            cum[k - j0 + 1] = cum[k - j0] + 0.5 * (f[k + 1] - f[k]) * (val[k - j0] + val[k - j0 + 1])
        trap = cum[j1 - j0 + 1]
        f_a = f[j0]
        f_b = f[j1 + 1]
        w = cmath.sqrt(z)
        g_a = _antiderivative(f_a, c, w)
        corr = _antiderivative(f_b, c, w) - g_a - trap
        tail_a = 0.0
        if tail_terms:
            h_a = f[j0] - f[j0 - 1] if j0 > 0 else 0.0
            h_b = f[j1 + 2] - f[j1 + 1] if j1 + 1 < n - 1 else 0.0
            tail_a = -h_a * h_a * _slope(f_a, c, z) / 12.0
            corr = corr + tail_a + h_b * h_b * _slope(f_b, c, z) / 12.0
        total[ra, rb] += corr
        for e in range(n_edges):
            k = edge_k[e]
            tau = edge_tau[e]
            if k > j1 or (k == j1 and tau >= 1.0):
                band_edge[ra, rb, e] += corr
            elif k >= j0:
                local = k - j0
                t_k = cum[local + 1] - cum[local]
                cum_k = cum[local]
                band_edge[ra, rb, e] += _antiderivative(edge_f[e], c, w) - g_a - cum_k - tau * t_k + tail_a
    if end_terms:  # the grid's own ends (the numpy twin's _end_terms)
        x0, x1, x2 = f[0], f[1], f[2]
        at = x0
        slope = ((2.0 * at - x1 - x2) / ((x0 - x1) * (x0 - x2)) * ra0
                 + (2.0 * at - x0 - x2) / ((x1 - x0) * (x1 - x2)) * ra1
                 + (2.0 * at - x0 - x1) / ((x2 - x0) * (x2 - x1)) * ra2)
        h = f[1] - f[0]
        end_a = 1.0 * (h * h / 12.0) * slope
        x0, x1, x2 = f[n - 3], f[n - 2], f[n - 1]
        at = x2
        slope = ((2.0 * at - x1 - x2) / ((x0 - x1) * (x0 - x2)) * rb0
                 + (2.0 * at - x0 - x2) / ((x1 - x0) * (x1 - x2)) * rb1
                 + (2.0 * at - x0 - x1) / ((x2 - x0) * (x2 - x1)) * rb2)
        h = f[n - 1] - f[n - 2]
        end_b = -1.0 * (h * h / 12.0) * slope
        total[ra, rb] = total[ra, rb] + end_a + end_b
        for e in range(n_edges):
            k = edge_k[e]
            tau = edge_tau[e]
            if k > 0 or tau > 0:
                band_edge[ra, rb, e] += end_a
            if k == n - 2 and tau >= 1.0:
                band_edge[ra, rb, e] += end_b
