"""Per-sample frequencies with an acoustic source (issue 15 item 3): ``solve(system, f_hz)`` and
``acoustic_psd`` with ``f_hz`` of shape (S, E), one row of points per sample, in any order.

Oracle: each sample solved alone on its own row, sorted, as a 1-D common grid (the path whose
acoustic response tests/test_acoustic.py checks against closed forms, CalculiX and averages of
plane waves). The per-sample solve evaluates every factor at each sample's own points: the
pressure PSD, J(k = 2 pi f / c), the receptances, the apparent masses and the damped residual.
So the two must agree to rounding, for every element of every PSD (rtol 1e-10, atol 0), and
not merely to interpolation accuracy:

* with one sound speed, both factor S_Gamma = L L^H the same way, point by point (eigenvalues
  below 1e-12 of the largest, and the spline's small negative ones, dropped). The raw
  spline-interpolated J would differ from that factor by up to 2e-6 of a PSD at 20 Hz;
* with a sampled sound speed, both read the same dense k table.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.carriers.plate import SimplySupportedPlate
from impmob_uq.equipment.measured import MeasuredUnit
from impmob_uq.errors import InputError
from impmob_uq.levels.spec import BreakpointSpec
from impmob_uq.model import CoupledSystem, EquipmentUnit, Excitation, Source
from impmob_uq.physics.acoustic import AcousticField, SplTable
from impmob_uq.physics.impedance import apparent_mass
from impmob_uq.solver import acoustic_psd, solve
from impmob_uq.study.config import load_study
from impmob_uq.uq.apply import apply_samples

STUDY = Path(__file__).resolve().parents[1] / "studies" / "metop_panel_acoustic.toml"
THIRD = [20, 25, 31.5, 40, 50, 63, 80, 100, 125, 160, 200, 250, 315, 400, 500, 630, 800, 1000, 1250, 1600, 2000]


@pytest.fixture(scope="module")
def study():
    return load_study(STUDY)


def _rows(n_samples, n_points, seed, lo=20.0, hi=2000.0):
    """Unsorted per-sample points (the solve is pointwise in frequency)."""
    return np.random.default_rng(seed).uniform(lo, hi, (n_samples, n_points))


def _alone(system, row, **kw):
    """The response on ``row`` from the common-grid path: solved on the sorted row, put back in
    the row's order (psd and each path's psd, leading sample axis kept)."""
    order = np.argsort(row)
    back = np.argsort(order)
    r = solve(system, row[order], check_truncation=False, **kw)
    paths = {} if r.path_psd is None else {k: v[..., back, :] for k, v in r.path_psd.items()}
    return r.psd[..., back, :], paths


def _close(a, b):
    np.testing.assert_allclose(a, b, rtol=1e-10, atol=0)


def test_sampled_acoustic_study_on_per_sample_grids_equals_each_sample_alone(study):
    # the shipped acoustic study (plate with 72 modes, 8 units, diffuse field + base input) with
    # three samples of its parameter space: a sound speed, an acoustic level and a mechanical
    # scale per sample. Rows of 7 unsorted points in 20-2000 Hz. Measured: the acoustic path 0
    # (same arithmetic), the mechanical path and the total up to 2.4e-13 (the common grid's
    # compiled kernel against the numpy path).
    unit = np.random.default_rng(3).random((3, study.space.dimension))
    values = study.space.transform(unit)
    batch, scale = apply_samples(study.system, study.bindings(), values)
    ac = next(s for s in batch.excitation.sources if s.kind == "acoustic")
    assert np.shape(ac.sound_speed_m_s) == (3,) and np.shape(ac.scale) == (3,)
    assert any(s.kind == "base" for s in batch.excitation.sources)
    f = _rows(3, 7, seed=5)
    w = np.full(f.shape, 0.25)
    r = solve(batch, f, check_truncation=False, psd_scale=scale, keep_paths=True, mean_square_weights=w)
    assert r.psd.shape == (3, 7, len(r.channels.names)) and r.f_hz.shape == (3, 7)
    for i in range(3):
        one, si = apply_samples(study.system, study.bindings(), values[i:i + 1])
        psd, paths = _alone(one, f[i], psd_scale=si, keep_paths=True)
        _close(r.psd[i], psd[0])
        for k in ("acoustic", "mechanical"):
            _close(r.path_psd[k][i], paths[k][0])
        _close(r.mean_square[i], 0.25 * r.psd[i].sum(axis=0))
    # the acoustic path alone through acoustic_psd (no scale: the source's own per-sample level)
    pa = acoustic_psd(batch, f)
    for i in range(3):
        one = apply_samples(study.system, study.bindings(), values[i:i + 1])[0]
        order = np.argsort(f[i])
        _close(pa[i], acoustic_psd(one, f[i][order])[0][np.argsort(order)])


def test_one_sound_speed_on_per_sample_grids_equals_the_common_grid(study):
    # the study's nominal system (the field's sound speed, 343 m/s: the spline table and the
    # low-rank factor of S_Gamma) unbatched, with three rows of 9 points (rows broadcast with the
    # empty batch shape): each row equals the common-grid solve on it. Measured: the acoustic
    # path 0, the total 3.5e-14, the row of common-grid points 7.2e-14.
    f = _rows(3, 9, seed=8)
    r = solve(study.system, f, check_truncation=False, keep_paths=True)
    assert r.psd.shape[:2] == (3, 9)
    for i in range(3):
        psd, paths = _alone(study.system, f[i], keep_paths=True)
        _close(r.psd[i], psd)
        _close(r.path_psd["acoustic"][i], paths["acoustic"])
    # a row equal to every 25th point of the study's common grid: the 1-D solve's numbers
    grid = study.f_hz[::25]
    _close(solve(study.system, grid[None], check_truncation=False).psd[0],
           solve(study.system, grid, check_truncation=False).psd)


def _plane_wave_system():
    """A small plate under a plane wave (complex Hermitian J), hysteretic with the damped
    residual, batched over two damping values and acoustic levels: an effective-mass unit with
    modes at A and a measured rigid unit on two feet B1, B2 (the constrained form, reference
    channels)."""
    plate = SimplySupportedPlate.from_first_frequency(1.2, 0.9, 26.8, 116.6)
    pts, labels = [(0.3, 0.25), (0.8, 0.6), (1.0, 0.6)], ["A.z", "B1.z", "B2.z"]
    car = plate.carrier(pts, labels, max_frequency_hz=4000.0, damping=0.04, damping_model="hysteretic",
                        n_terms=200, surface_grid=(24, 18))
    car = replace(car, damping=np.array([[0.04], [0.07]]) * np.ones(car.n_modes))
    ua = EquipmentUnit.from_modes("A", "A.z", [(253.0, 0.658, 0.025), (453.0, 2.55, 0.025)], total_mass_kg=4.0)
    f_meas = np.geomspace(5.0, 5000.0, 600)
    m = apparent_mass(2 * np.pi * f_meas, [600.0], [0.03], [[np.sqrt(1.2)]], [[0.8]])
    ub = MeasuredUnit("M", ("B1.z", "B2.z"), f_meas, m, attachment=[[1.0], [1.0]], reference_dofs=("M.z",))
    field = AcousticField(model="plane_wave", incidence_deg=(40.0, 30.0))
    src = (Source("acoustic", "surface", SplTable(THIRD, [130.0] * 21), scale=np.array([1.0, 3.0]), field=field),
           Source("base", "z", BreakpointSpec.from_pairs([[20, 0.01], [2000, 0.01]], unit="g^2/Hz")))
    return CoupledSystem(car, (ua, ub), Excitation(src), damped_residual=True)


def _sample(system, i):
    car = system.carrier
    ac, base = system.excitation.sources
    return replace(system, carrier=replace(car, damping=car.damping[i:i + 1]),
                   excitation=Excitation((replace(ac, scale=ac.scale[i:i + 1]), base)))


def test_plane_wave_measured_unit_on_feet_and_damped_residual_on_per_sample_grids():
    # complex J (plane wave at 40 deg), a per-sample damping and acoustic scale, the hysteretic
    # damped residual r = 1 / (1 + j eta) per sample, an effective-mass unit (modal channels) and
    # a measured unit on two rigidly tied feet (reference-point channels), interpolated at each
    # sample's own points. Each sample equals the common-grid solve of that sample alone.
    # Measured: the acoustic path 0, the total 6.4e-16.
    system = _plane_wave_system()
    assert system.carrier.batch_shape == (2,)
    f = _rows(2, 7, seed=11)
    r = solve(system, f, check_truncation=False, keep_paths=True)
    names = r.channels.names
    assert any(n.startswith("M/") for n in names) and any("modal" in n for n in names)
    for i in range(2):
        psd, paths = _alone(_sample(system, i), f[i], keep_paths=True)
        _close(r.psd[i], psd[0])
        _close(r.path_psd["acoustic"][i], paths["acoustic"][0])
    # the two samples differ (damping 4 % against 7 %, level x 3): the rows are not copies
    assert not np.allclose(r.path_psd["acoustic"][1], 3 * r.path_psd["acoustic"][0], rtol=1e-3)


def test_per_sample_grids_that_do_not_fit_the_acoustic_batch_are_refused(study):
    # the carrier and units unbatched, the sound speed per sample (3,): four rows do not broadcast
    ac = next(s for s in study.system.excitation.sources if s.kind == "acoustic")
    three = replace(study.system, excitation=Excitation((replace(ac, sound_speed_m_s=np.array([330.0, 343.0, 350.0])),)))
    with pytest.raises(InputError, match=r"per-sample shape \(4, 5\).*broadcast with the system's batch shape \(3,\)"):
        solve(three, _rows(4, 5, seed=1), check_truncation=False)
    with pytest.raises(InputError, match="value -1.0; expected finite frequencies > 0 Hz"):
        acoustic_psd(three, -np.ones((3, 2)))
