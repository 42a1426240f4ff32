"""Two-mode model of a pair of close sampled maxima, for the peak-corrected trapezoid rule.

:func:`impmob_uq.physics.spectral.peak_corrections` fits one pole pair ``L(f) = 2 Re(c / (f**2 - z))``
at each sampled maximum, over the maximum and two points each side. Two coupled modes a few grid
steps apart defeat it: each window holds the other mode's flank, neither fit reproduces its
points, and the pair is left to the bare trapezoid rule (on bus_bdf, two modes 1.2 Hz apart at
41 Hz on a 0.3 Hz step: 7e-3 of the mean square). A viscously damped response is, in ``x = f**2``,
a rational function whose partial fractions are such pole pairs, one per mode, so two modes
together are exactly

    psd = N(u) / D(u),   D quartic (monic), N cubic,   u = (x - x_i) / (x_i sigma)

(``x_i`` the first maximum's ``f**2``, ``sigma`` the largest ``|x / x_i - 1|`` of the window, so
that ``|u| <= 1``), and ``N / D = sum over the roots r of D of N(r) / (D'(r) (u - r))``: two pole
pairs with complex residues, nothing else. Its eight coefficients are fitted by linear least
squares (Levy's linearization ``psd D(u) - N(u) = 0``, the normal equations summed point by point
and solved by Gaussian elimination with partial pivoting) over the two maxima and
``max(2, (9 - gap) // 2)`` points beyond each (nine points or more); the roots by Newton's method
from each maximum, the second after deflating the first's real quadratic factor.

Only maxima standing :data:`PROMINENCE` times above the window's ends are tried (the ripple of a
noisy measured apparent mass makes many maxima whose single fits fail). The pair is kept when
both roots in the upper half plane are found, each mode's ``sqrt(Re z)`` lies between its
maximum's neighbours, and the model reproduces every point of the window and :data:`CHECK_POINTS`
beyond each end within the single fit's tolerance; a mode whose half-width exceeds the resolved
limit gets no correction. One maximum over two modes (``i == j``, a window of four points each
side) is kept when one mode lies between the maximum's neighbours and the other within three
points of it, or beyond them but resolved (the background's pole, left to the trapezoid rule).

Plain Python on scalars and small arrays: the numpy twin calls :func:`fit_pair` per candidate
(about 0.3 ms each: a few per row on a noisy measured apparent mass, 1.3 s for 816 rows of
metop_panel_equipment against 0.04 s without the stage; few elsewhere; the extra ``fast`` makes
it microseconds), the compiled twin (:mod:`impmob_uq.physics.peak_fused`) compiles this same
function with numba, so the two agree to rounding.

Developers: numba caches ``peak_fused._row`` with this function compiled into it, and its cache
is keyed on ``peak_fused.py``'s timestamp only. After editing this file, touch ``peak_fused.py`` (or
delete ``impmob_uq/physics/__pycache__/peak_fused*.nb*``), or the compiled twin keeps the old code.
"""

from __future__ import annotations

import math

import numpy as np

#: two sampled maxima at most this many grid intervals apart are fitted together when either
#: single fit fails (the single five-point window reaches two points each side)
PAIR_GAP = 4
#: the model, fitted on its window, must also predict this many points beyond each end (eight
#: coefficients on nine or more points leave the fit itself little to prove)
CHECK_POINTS = 2
#: the maxima must stand this many times above the window's ends
PROMINENCE = 2.0
#: Newton iterations on each root at most
NEWTON_STEPS = 60


def fit_pair(f, x, q, i, j, tol, resolved_steps):
    """Two-mode model of the sampled maxima ``i < j`` (or one maximum, ``i == j``) of row ``q`` on the
    grid ``f`` (``x = f**2``).

    Returns ``(ok, keep_i, c_i, z_i, keep_j, c_j, z_j)``: ``ok`` the pair is accepted (module
    docstring); ``keep_*`` its mode at that maximum gets a correction (not resolved); the
    models ``L = 2 Re(c / (f**2 - z))`` with ``Im z > 0``.
    """
    n = f.size
    nothing = (False, False, 0j, 0j, False, 0j, 0j)
    gap = j - i
    half = max(2, (9 - gap) // 2)  # nine points or more
    a = i - half
    b = j + half
    if gap == 1 or gap < 0 or a < 0 or b > n - 1:
        return nothing
    edge = max(q[a], q[b])  # a resonance, not the ripple of noisy data (spectral._fit_pairs filters alike)
    if not (q[i] > PROMINENCE * edge and q[j] > PROMINENCE * edge):
        return nothing
    xc = x[i]
    sigma = 0.0
    ymax = 0.0
    for k in range(a, b + 1):
        sigma = max(sigma, abs(x[k] / xc - 1.0))
        ymax = max(ymax, q[k])
    if not (sigma > 0 and ymax > 0):
        return nothing
    # normal equations of the rows (1, u, u^2, u^3, -y u^3, -y u^2, -y u, -y | y u^4), y = q / ymax,
    # unknowns (n0, n1, n2, n3, d3, d2, d1, d0), summed point by point
    aug = np.zeros((8, 9))
    row = np.empty(9)
    for k in range(a, b + 1):
        u = (x[k] / xc - 1.0) / sigma
        y = q[k] / ymax
        u2 = u * u
        u3 = u2 * u
        row[0] = 1.0
        row[1] = u
        row[2] = u2
        row[3] = u3
        row[4] = -y * u3
        row[5] = -y * u2
        row[6] = -y * u
        row[7] = -y
        row[8] = y * u2 * u2
        for r in range(8):
            for s in range(9):
                aug[r, s] += row[r] * row[s]
    for col in range(8):  # Gaussian elimination with partial pivoting
        piv = col
        for r in range(col + 1, 8):
            if abs(aug[r, col]) > abs(aug[piv, col]):
                piv = r
        if not (abs(aug[piv, col]) > 0) or not math.isfinite(aug[piv, col]):
            return nothing
        if piv != col:
            for s in range(9):
                t = aug[col, s]
                aug[col, s] = aug[piv, s]
                aug[piv, s] = t
        for r in range(col + 1, 8):
            m = aug[r, col] / aug[col, col]
            for s in range(col, 9):
                aug[r, s] -= m * aug[col, s]
    sol = np.empty(8)
    for r in range(7, -1, -1):
        acc = aug[r, 8]
        for s in range(r + 1, 8):
            acc -= aug[r, s] * sol[s]
        sol[r] = acc / aug[r, r]
    n0, n1, n2, n3, d3, d2, d1, d0 = sol[0], sol[1], sol[2], sol[3], sol[4], sol[5], sol[6], sol[7]
    for v in (n0, n1, n2, n3, d3, d2, d1, d0):
        if not math.isfinite(v):
            return nothing
    # the roots near each maximum: Newton from the first maximum a step above the real axis, then
    # from the root of the quadratic left after deflating (u - r1)(u - conj r1) = u^2 + p1 u + p0
    uj = (x[j] / xc - 1.0) / sigma
    du = (x[i + 1] / xc - 1.0) / sigma
    r1 = complex(0.0 if gap else -du, du)  # one maximum: from its left neighbour
    r2 = r1
    for which in range(2):
        r = r1
        if which == 1:
            p1 = -2.0 * r1.real
            p0 = r1.real * r1.real + r1.imag * r1.imag
            e1 = d3 - p1
            e0 = d2 - p0 - p1 * e1
            disc = e0 - 0.25 * e1 * e1
            if not (disc > 0):
                return nothing
            r = complex(-0.5 * e1, math.sqrt(disc))
        settled = False
        for _ in range(NEWTON_STEPS):
            p = r + d3  # D(r) and D'(r) by Horner's scheme
            dp = p + r
            p = p * r + d2
            dp = dp * r + p
            p = p * r + d1
            dp = dp * r + p
            p = p * r + d0
            if dp == 0:
                break
            step = p / dp
            r = r - step
            if abs(step) <= 1e-14 * abs(r):
                settled = True
                break
        if not (settled and math.isfinite(r.real) and math.isfinite(r.imag) and r.imag != 0):
            return nothing
        if which == 0:
            r1 = r
        else:
            r2 = r
    if r1.imag < 0:
        r1 = r1.conjugate()
    if r2.imag < 0:
        r2 = r2.conjugate()
    if abs(r2 - r1) <= 1e-9 * max(abs(r1), abs(r2), abs(uj)):
        return nothing  # one root twice
    if r2.real < r1.real:
        r1, r2 = r2, r1
    # residues: c_u = N(r) / D'(r) in u; in x: 1 / (u - r) = xc sigma / (x - z), z = xc (1 + sigma r)
    out = []
    for k, r in ((i, r1), (j, r2)):
        num = ((n3 * r + n2) * r + n1) * r + n0
        dp = ((4.0 * r + 3.0 * d3) * r + 2.0 * d2) * r + d1
        c = (num / dp) * (xc * sigma * ymax)
        z = xc * (1.0 + sigma * r)
        if not (math.isfinite(c.real) and math.isfinite(c.imag) and math.isfinite(z.real) and z.real > 0
                and z.imag > 0):
            return nothing
        f0 = math.sqrt(z.real)
        step = 0.5 * (f[k + 1] - f[k - 1])
        unresolved = z.imag / (2.0 * f0) < resolved_steps * step
        if gap == 0 and not (f[k - 3] < f0 < f[k + 3]):
            # one maximum: a pole beyond three points is the background's, left to the trapezoid
            # rule where the grid resolves it
            if unresolved:
                return nothing
        elif gap > 0 and not (f[k - 1] < f0 < f[k + 1]):
            return nothing
        out.append((unresolved, c, z))
    if gap == 0:  # one maximum: one of the modes is its peak
        near = False
        for _, c, z in out:
            near = near or (f[i - 1] < math.sqrt(z.real) < f[i + 1])
        if not near:
            return nothing
    for k in range(max(a - CHECK_POINTS, 0), min(b + CHECK_POINTS, n - 1) + 1):
        # the model reproduces the window and predicts the points beyond it
        if not (q[k] > 0):
            return nothing
        model = 0.0
        for _, c, z in out:
            d = x[k] - z.real
            model += 2.0 * (c.real * d - c.imag * z.imag) / (d * d + z.imag * z.imag)
        if not (abs(model / q[k] - 1.0) < tol):
            return nothing
    return True, out[0][0], out[0][1], out[0][2], out[1][0], out[1][1], out[1][2]
