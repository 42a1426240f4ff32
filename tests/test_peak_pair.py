"""Two close modes in the peak-corrected trapezoid rule (physics/peak_pair.py), against closed forms.

The oracle: two viscously damped modes, ``psd = |a1 / D1 + a2 / D2|**2`` with
``D = fn**2 - f**2 + 2 j zeta fn f``, integrated by scipy's ``quad`` (relative 1e-13). In ``x = f**2``
that PSD is a proper rational function with the poles ``fn**2 (1 - 2 zeta**2) +- 2 j zeta fn**2
sqrt(1 - zeta**2)`` of each mode, exactly the two-mode model, so the rule's remaining error is the
window's and the background's, not the model's.
"""

import numpy as np
import pytest
from scipy.integrate import quad

from impmob_uq.physics import spectral
from impmob_uq.physics.peak_pair import fit_pair
from impmob_uq.physics.spectral import mean_square, peak_corrections


def two_modes(f, modes):
    h = sum(a / (fn**2 - f**2 + 2j * z * fn * f) for fn, z, a in modes)
    return np.abs(h) ** 2


def exact(modes, lo, hi):
    return quad(lambda t: two_modes(t, modes), lo, hi, points=[m[0] for m in modes], limit=500, epsabs=0,
                epsrel=1e-13)[0]


GRID = np.geomspace(30.0, 55.0, 40)  # 1.6 % steps (0.62 Hz at 40 Hz) for modes of 0.4-0.6 % damping

# (modes, trapezoid rule's error, maxima sampled): measured, the rule's error below 2e-5 in every case
CASES = [
    ([(40.0, 0.005, 1.0), (41.2, 0.005, 0.8)], -2.45e-1, 2),  # two maxima three intervals apart
    ([(40.0, 0.005, 1.0), (41.0, 0.005, 0.8)], -8.70e-2, 2),  # two intervals apart
    ([(40.0, 0.005, 1.0), (42.0, 0.005, 0.8)], -1.98e-1, 2),  # four apart, PAIR_GAP
    ([(40.0, 0.006, 1.0), (40.5, 0.006, 0.7)], -1.58e-1, 1),  # one sampled maximum over both
    ([(40.0, 0.004, 1.0), (41.5, 0.004, -0.6)], -2.21e-1, 3),  # opposite signs: an antiresonance between
]


@pytest.mark.parametrize("modes, trap_error, n_max", CASES)
def test_close_modes_integrated_within_2e5(twin, modes, trap_error, n_max):
    p = two_modes(GRID, modes)
    ms = exact(modes, GRID[0], GRID[-1])
    sampled = np.count_nonzero((p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:]))
    assert sampled == n_max
    assert np.trapezoid(p, GRID) / ms - 1 == pytest.approx(trap_error, rel=0.01)
    # single-mode fits alone (the pair stage switched off) leave the trapezoid rule's error: the
    # five-point windows hold the other mode's flank
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(spectral, "fit_pair", lambda *a: (False, False, 0j, 0j, False, 0j, 0j))
        mp.setattr(spectral, "HAVE_PEAK_FUSED", False)
        assert abs(mean_square(GRID, p, quadrature="peak") / ms - 1) > 0.05
    assert abs(mean_square(GRID, p, quadrature="peak") / ms - 1) < 2e-5


def test_twins_agree_on_pairs():
    pytest.importorskip("numba")
    rows = np.stack([two_modes(GRID, m) for m, _, _ in CASES])
    edges = [[30.0, 40.3], [40.3, 55.0], [39.0, 43.0]]
    a = peak_corrections(GRID, rows, edges, use_compiled=False)
    b = peak_corrections(GRID, rows, edges, use_compiled=True)
    scale = np.trapezoid(rows, GRID)
    assert np.max(np.abs(a[0] - b[0]) / scale) < 1e-12
    assert np.max(np.abs(a[1] - b[1]) / scale[:, None]) < 1e-12


def test_fit_pair_recovers_the_modes_poles():
    # the exact two-mode PSD: its poles in x = f^2 are fn^2 (1 - 2 zeta^2) + 2 j zeta fn^2 sqrt(1 - zeta^2)
    modes = CASES[0][0]
    p = two_modes(GRID, modes)
    i, j = np.flatnonzero((p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:])) + 1
    ok, keep_i, c_i, z_i, keep_j, c_j, z_j = fit_pair(GRID, GRID**2, p, i, j, 0.05, 2.0)
    assert ok and keep_i and keep_j
    for (fn, z, _), pole in zip(modes, (z_i, z_j)):
        expected = fn**2 * (1 - 2 * z**2) + 2j * z * fn**2 * np.sqrt(1 - z**2)
        assert abs(pole / expected - 1) < 1e-9
    # the model reproduces the PSD between the grid points too
    f = np.linspace(39.0, 42.5, 50)
    model = sum(2 * np.real(c / (f**2 - z)) for c, z in ((c_i, z_i), (c_j, z_j)))
    np.testing.assert_allclose(model, two_modes(f, modes), rtol=1e-8)


def test_fit_pair_refuses_what_it_cannot_fit():
    p = two_modes(GRID, CASES[0][0])
    i, j = np.flatnonzero((p[1:-1] > p[:-2]) & (p[1:-1] >= p[2:])) + 1
    x = GRID**2
    assert not fit_pair(GRID, x, p, 1, j, 0.05, 2.0)[0]  # the window runs off the grid
    assert not fit_pair(GRID, x, p, i, i + 1, 0.05, 2.0)[0]  # adjacent maxima cannot be
    noisy = p * (1 + 0.2 * np.random.default_rng(1).standard_normal(p.size))  # not a two-mode shape
    assert not fit_pair(GRID, x, noisy, i, j, 0.05, 2.0)[0]
    flat = np.ones(GRID.size)  # no poles near the maxima
    assert not fit_pair(GRID, x, flat, i, j, 0.05, 2.0)[0]
