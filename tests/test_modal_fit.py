"""Modal fit of a measured apparent mass (issue 11, oracle 3): poles and effective masses of a known
modal unit recovered from its exact FRF with 1 % noise (fixed seed).

Expected precision (why the tolerances): with relative complex noise of rms sigma = 1 % and a
log grid of step r = ln(100) / 2000 = 2.3e-3, a mode of damping xi has N = 2 xi / r ~ 17-26
points in its half-power band. A peak's frequency is then known to about sigma xi / sqrt(N)
~ 5e-5 (relative), its effective mass and damping to about sigma / sqrt(N) ~ 2.5e-3, the residual
mass (all N = 2000 points) to about sigma / sqrt(2000) ~ 2e-4. Tolerances: 5e-4 on frequencies,
1 % on effective masses, 3 % on damping, 1 % on the residual mass (4 to 10 times the estimates).
A fit that is right leaves the noise: rms relative error sigma (0.8-1.2 sigma overall, below
1.6 sigma in every third-octave band; a missed mode leaves tens of % in its band).
"""

from __future__ import annotations

import numpy as np
import pytest

from impmob_uq.equipment.measured import MeasuredUnit
from impmob_uq.equipment.modal_fit import fit_apparent_mass, fit_measured_unit, fit_quality, third_octave_bands
from impmob_uq.errors import InputError
from impmob_uq.model import EquipmentUnit
from impmob_uq.physics.impedance import apparent_mass

SIGMA = 0.01
F = np.geomspace(20, 2000, 2000)


def exact(unit, f=F):
    return apparent_mass(2 * np.pi * f, unit.natural_frequency_hz, unit.damping_ratio, unit.participation,
                         unit.residual_mass)


def noisy(m, seed=1):
    rng = np.random.default_rng(seed)
    return m * (1 + SIGMA * (rng.normal(size=m.shape) + 1j * rng.normal(size=m.shape)) / np.sqrt(2))


def test_one_dof_fit_recovers_frequencies_effective_masses_and_damping():
    fn, meff, xi, mb = np.array([120.0, 310.0, 780.0]), np.array([4.0, 2.0, 1.0]), np.array([0.02, 0.03, 0.025]), 1.5
    true = EquipmentUnit("BOX", ("BOX.z",), fn, xi, np.sqrt(meff)[:, None], [[mb]], total_mass_kg=8.5)
    meas = MeasuredUnit("BOX", ("BOX.z",), F, noisy(exact(true)), total_mass_kg=8.5)
    fit = fit_measured_unit(meas)  # the mode count from the peaks
    u = fit.unit
    assert isinstance(u, EquipmentUnit) and u.interface_dofs == ("BOX.z",) and u.total_mass_kg == 8.5
    assert u.n_modes == 3
    assert np.max(np.abs(u.natural_frequency_hz / fn - 1)) < 5e-4  # observed 3.9e-5
    assert np.max(np.abs(u.participation[:, 0] ** 2 / meff - 1)) < 0.01  # observed 2.8e-4
    assert np.max(np.abs(u.damping_ratio / xi - 1)) < 0.03  # observed 1.2e-3
    assert u.residual_mass[0, 0] == pytest.approx(mb, rel=0.01)  # observed 2e-4
    assert float(u.rigid_mass[0, 0]) == pytest.approx(meff.sum() + mb, rel=0.01)
    assert 0.8 * SIGMA < fit.rms_relative_error["BOX.z"] < 1.2 * SIGMA  # observed 1.04 sigma
    q = fit.quality
    assert set(q["dof"]) == {"BOX.z", "all"}
    assert q["n_points"].sum() == 2 * F.size  # every point in one band, per DOF row and "all"
    assert q["rms_relative_error"].max() < 1.6 * SIGMA  # observed 1.19 sigma
    assert fit.worst_band()["band_center_hz"] in set(q["band_center_hz"])


@pytest.mark.slow
def test_three_dof_fit_recovers_participation_vectors_and_the_residual_matrix():
    """Four modes coupling x, z and ry (a 3-DOF apparent-mass matrix): the rank-one fit and the
    joint refinement give each L_n (up to its sign) and m_B."""
    fn, xi = np.array([150.0, 260.0, 480.0, 900.0]), np.array([0.02, 0.03, 0.025, 0.02])
    L = np.array([[1.5, 0.3, 0.2], [0.2, 1.8, -0.1], [0.4, -0.3, 0.15], [0.1, 0.9, 0.05]])
    mb = np.diag([2.0, 2.5, 0.05])
    dofs = ("U.x", "U.z", "U.ry")
    true = EquipmentUnit("U", dofs, fn, xi, L, mb)
    fit = fit_apparent_mass(F, noisy(exact(true)), dofs, name="U", n_modes=4)
    u = fit.unit
    assert np.max(np.abs(u.natural_frequency_hz / fn - 1)) < 5e-4  # observed 6.2e-5
    got = u.participation * np.sign(np.sum(u.participation * L, axis=1))[:, None]
    meff_true, meff_fit = np.sum(L**2, axis=1), np.sum(got**2, axis=1)
    assert np.max(np.abs(meff_fit / meff_true - 1)) < 0.01  # observed 5.2e-4
    assert np.max(np.abs(got - L)) < 0.01 * np.max(np.abs(L))  # observed 3.1e-4 kg^1/2
    assert np.max(np.abs(u.residual_mass - mb)) < 0.01 * np.max(mb)  # observed 4.9e-4 kg
    assert all(0.8 * SIGMA < fit.rms_relative_error[d] < 1.2 * SIGMA for d in dofs + ("all",))


def test_exact_data_are_fitted_to_rounding():
    true = EquipmentUnit("U", ("U.z",), [200.0, 700.0], [0.02, 0.04], [[2.0], [1.0]], [[0.5]])
    fit = fit_apparent_mass(F, exact(true), ("U.z",), n_modes=2)
    assert np.allclose(fit.unit.natural_frequency_hz, [200.0, 700.0], rtol=1e-8)
    assert fit.rms_relative_error["all"] < 1e-8


def test_third_octave_bands_and_quality_columns():
    b = third_octave_bands(20.0, 2000.0)
    assert b[0, 1] == pytest.approx(10**1.3) and b[-1, 1] == pytest.approx(10**3.3)
    assert np.allclose(b[1:, 0], b[:-1, 2])  # contiguous
    m = np.ones((F.size, 1, 1), complex)
    q = fit_quality(F, m, 1.1 * m, ("z",))
    assert list(q.columns) == ["dof", "band_center_hz", "band_low_hz", "band_high_hz", "n_points",
                               "rms_relative_error"]
    assert np.allclose(q["rms_relative_error"], 0.1)  # a 10 % error everywhere is 0.1 in every band


def test_a_fit_without_peaks_or_with_too_many_modes_is_refused():
    flat = np.full((F.size, 1, 1), 3.0 + 0j)
    with pytest.raises(InputError, match=r"no resonance peak"):
        fit_apparent_mass(F, flat, ("z",))
    true = EquipmentUnit("U", ("U.z",), [200.0], [0.02], [[2.0]], [[0.5]])
    with pytest.raises(InputError, match=r"3 modes asked for but only 1 peak"):
        fit_apparent_mass(F, exact(true), ("U.z",), n_modes=3)


def test_a_mode_seen_only_in_a_rotation_is_found():
    """z in kg and ry in kg m^2 (a 0.01 kg m^2 unit): the 400 Hz mode moves ry only (0.0025 kg m^2 of
    effective inertia). Peak picking scales each DOF by its own median, so the mode is found (on the
    raw sum |M_zz| + |M_ryry| it is lost below the noise peaks, 0.016 decades: only 1 mode was found)."""
    dofs = ("U.z", "U.ry")
    true = EquipmentUnit("U", dofs, [150.0, 400.0], [0.02, 0.02], [[2.0, 0.0], [0.0, 0.05]],
                         np.diag([1.0, 0.01]))
    fit = fit_apparent_mass(F, noisy(exact(true)), dofs, name="U")
    assert fit.unit.n_modes == 2
    assert fit.unit.natural_frequency_hz == pytest.approx([150.0, 400.0], rel=5e-4)
    assert fit.unit.participation[1, 1] ** 2 == pytest.approx(0.0025, rel=0.02)
