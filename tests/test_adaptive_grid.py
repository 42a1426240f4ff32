"""Adaptive analysis grid (issue 15 item 3): physics/grid.py adaptive_grid,
solver.adaptive_frequency_grid and the study key [frequency] spacing = "adaptive".

Oracles: scipy's adaptive quadrature (quad) of a closed-form resonance, and the trapezoid rms
on a 30000-point log grid (0.015 % steps, 100 x finer than the studies' half-power bands: its
own error is below 1e-8).
"""

from pathlib import Path

import numpy as np
import pytest
from scipy.integrate import quad

from impmob_uq.errors import InputError
from impmob_uq.physics.grid import adaptive_grid
from impmob_uq.physics.spectral import rms
from impmob_uq.solver import adaptive_frequency_grid, solve
from impmob_uq.study.config import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def sdof(f, f0=150.0, zeta=0.02):
    """|H|^2 of a base-driven oscillator (transmissibility squared), closed form."""
    r = f / f0
    return (1 + (2 * zeta * r) ** 2) / ((1 - r**2) ** 2 + (2 * zeta * r) ** 2)


def test_single_resonance_against_quad():
    psd_of = lambda f: np.stack([sdof(f), sdof(f, 700.0, 0.01)], axis=-1)
    g = adaptive_grid(psd_of, 20.0, 2000.0, tolerance=1e-4)
    assert g.converged
    for k, (f0, z) in enumerate([(150.0, 0.02), (700.0, 0.01)]):
        exact = np.sqrt(quad(sdof, 20.0, 2000.0, args=(f0, z), points=[f0], limit=500, epsabs=0, epsrel=1e-12)[0])
        got = rms(g.f_hz, psd_of(g.f_hz)[:, k])
        assert abs(got / exact - 1) < 1e-4
    assert g.rms_error <= 1e-4 and g.f_hz.size <= 12000 // 4
    # band edges become grid points
    g2 = adaptive_grid(psd_of, 20.0, 2000.0, band_edges_hz=[[100.0, 200.0], [500.0, 1000.0]])
    assert {100.0, 200.0, 500.0, 1000.0} <= set(g2.f_hz.tolist())


@pytest.mark.parametrize("name", ["quick", "metop_panel_uq", "metop_panel_uq_plate",
                                  pytest.param("metop_panel_equipment", marks=pytest.mark.slow)])
def test_shipped_studies_nominal_rms_within_1e3(name):
    study = load_study(STUDIES / f"{name}.toml")
    fr = study.frequency
    g = adaptive_frequency_grid(study.system, fr.min_hz, fr.max_hz)
    assert g.converged
    fine = np.geomspace(fr.min_hz, fr.max_hz, 30000)
    ref = rms(fine, solve(study.system, fine, check_truncation=False).psd, axis=-2)
    got = rms(g.f_hz, solve(study.system, g.f_hz, check_truncation=False).psd, axis=-2)
    assert np.max(np.abs(got / ref - 1)) < 1e-3
    assert np.max(np.abs(got / ref - 1)) <= 1.5 * g.rms_error + 1e-6  # the estimate is the error


def test_bad_input():
    with pytest.raises(InputError, match="tolerance"):
        adaptive_grid(lambda f: sdof(f)[:, None], 20.0, 2000.0, tolerance=2.0)
    with pytest.raises(InputError, match="range"):
        adaptive_grid(lambda f: sdof(f)[:, None], 200.0, 20.0)


def _quick_text(frequency_lines):
    text = (STUDIES / "quick.toml").read_text()
    start = text.index("[frequency]")
    end = text.index("\n[", start + 1)
    return text[:start] + "[frequency]\n" + frequency_lines + text[end:]


def test_study_key_spacing_adaptive():
    fixed = load_study(STUDIES / "quick.toml")
    lines = f"min_hz = {fixed.frequency.min_hz}\nmax_hz = {fixed.frequency.max_hz}\npoints = 3000\n"
    study = load_study(_quick_text(lines + 'spacing = "adaptive"\ntolerance = 1e-3\n'), base_dir=STUDIES)
    g = adaptive_frequency_grid(fixed.system, fixed.frequency.min_hz, fixed.frequency.max_hz, max_points=3000)
    assert study.frequency.spacing == "adaptive" and np.array_equal(study.f_hz, g.f_hz)
    assert study.f_hz.size < 3000
    with pytest.raises(Exception, match="tolerance"):
        load_study(_quick_text(lines + 'spacing = "log"\ntolerance = 1e-3\n'), base_dir=STUDIES)
    # the default stays the fixed grid
    assert np.array_equal(fixed.f_hz, np.geomspace(fixed.frequency.min_hz, fixed.frequency.max_hz,
                                                   fixed.frequency.points))
