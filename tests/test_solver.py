"""Coupled impedance/mobility solver against oracles that are not the solver itself.

1. Eq. (1) two-DOF system solved directly.
2. Massless equipment (carrier's own response) and rigid equipment (exact added mass).
3. A beam FE carrier (24 DOFs) with three Craig-Bampton units (one on translation + rotation),
   assembled and solved directly; convergence with truncated modal bases.
5. Batched over samples equals a loop over samples.
"""

import warnings
from dataclasses import replace

import numpy as np
import pytest
import scipy.linalg as sla

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.model import Carrier, CoupledSystem, EquipmentUnit, Excitation, Source
from impmob_uq.solver import TruncationWarning, check_frequency_grid, solve
from impmob_uq.units import G0

from models import beam_carrier, beam_matrices, craig_bampton_unit, direct_interface_acceleration, direct_solve


class Flat:
    """White-noise PSD [g^2/Hz]."""

    def __init__(self, level=1.0):
        self.level = level

    def asd_at(self, f):
        return np.full(np.shape(f), self.level, dtype=float)


def sdof_carrier(m1, f1, xi1, with_g=True):
    """Carrier = one flexural mode + rigid body of a mass m1 on a spring to the base."""
    k1 = m1 * (2 * np.pi * f1) ** 2
    phi = 1 / np.sqrt(m1)
    return Carrier(natural_frequency_hz=[f1], damping=[xi1], mode_shapes=[[phi]],
                   participation=[[np.sqrt(m1)]], rigid_shapes=[[1.0]], mass_kg=m1,
                   static_compliance=[[1 / k1]] if with_g else None, dof_labels=["p"])


def eq1_direct(m1, f1, xi1, m2, f2, xi2, f):
    """Direct solve of the dimensional Eq. (1): absolute accelerations of m1, m2 per base accel."""
    w1, w2 = 2 * np.pi * f1, 2 * np.pi * f2
    k1, k2 = m1 * w1**2, m2 * w2**2
    c1, c2 = 2 * xi1 * m1 * w1, 2 * xi2 * m2 * w2
    out = []
    for w in 2 * np.pi * f:
        a = np.array([[k1 + k2 - w**2 * m1 + 1j * w * (c1 + c2), -k2 - 1j * w * c2],
                      [-k2 - 1j * w * c2, k2 - w**2 * m2 + 1j * w * c2]])
        rhs = np.array([k1 + 1j * w * c1, 0.0])  # base displacement 1 -> accel -w^2
        x = np.linalg.solve(a, rhs)  # absolute displacement per base displacement = accel ratio
        out.append(x)
    return np.array(out)


@pytest.mark.parametrize("with_g", [True, False])
def test_two_dof_equals_direct_eq1(with_g):
    # oracle 1: alpha = 0.5, lambda = 2, xi = 0.05 (the paper's Fig. 3 case), dimensional.
    m1, f1, m2, f2, xi = 10.0, 100.0, 5.0, 200.0, 0.05
    f = np.geomspace(5, 2000, 500)
    unit = EquipmentUnit.from_modes("L", "p", [(f2, m2, xi)])
    sysm = CoupledSystem(sdof_carrier(m1, f1, xi, with_g), [unit], Excitation.base(Flat()), use_residual=with_g)
    r = solve(sysm, f, keep_transfer=True, check_truncation=False)
    x = eq1_direct(m1, f1, xi, m2, f2, xi, f)
    # carrier mass absolute acceleration = interface acceleration
    np.testing.assert_allclose(r.h_accel[:, 0, 0], x[:, 0], rtol=1e-10, atol=0)
    # force on the unit = m2 * its absolute acceleration
    np.testing.assert_allclose(r.h_force[:, 0, 0], m2 * x[:, 1], rtol=1e-10, atol=0)
    # modal-mass acceleration channel: |U2|^2 per unit base PSD, in g^2/Hz for a 1 g^2/Hz input
    np.testing.assert_allclose(r.channel_psd("L/modal/f1"), np.abs(x[:, 1]) ** 2, rtol=1e-10)
    np.testing.assert_allclose(r.channel_psd("L/accel/p"), np.abs(x[:, 0]) ** 2, rtol=1e-10)


def test_hysteretic_carrier_equals_direct():
    # Eq. (13) hysteretic form: the carrier spring is k1 (1 + j eta).
    m1, f1, eta, m2, f2, xi2 = 8.0, 120.0, 0.06, 3.0, 150.0, 0.03
    f = np.geomspace(10, 1000, 300)
    car = replace(sdof_carrier(m1, f1, 0.0), damping=[eta], damping_model="hysteretic")
    unit = EquipmentUnit.from_modes("L", "p", [(f2, m2, xi2)])
    r = solve(CoupledSystem(car, [unit], Excitation.base(Flat())), f, keep_transfer=True)
    k1, k2 = m1 * (2 * np.pi * f1) ** 2, m2 * (2 * np.pi * f2) ** 2
    c2 = 2 * xi2 * m2 * 2 * np.pi * f2
    ref = []
    for w in 2 * np.pi * f:
        kk1 = k1 * (1 + 1j * eta)
        # relative-to-base formulation: damping of the carrier acts on relative motion
        a = np.array([[kk1 + k2 + 1j * w * c2 - w**2 * m1, -k2 - 1j * w * c2],
                      [-k2 - 1j * w * c2, k2 + 1j * w * c2 - w**2 * m2]])
        z = np.linalg.solve(a, -np.array([m1, m2]))  # relative displacement per base accel
        ref.append(1 - w**2 * z[0])
    np.testing.assert_allclose(r.h_accel[:, 0, 0], np.array(ref), rtol=1e-10)


def test_massless_equipment_leaves_carrier_response():
    # oracle 2a: zero apparent mass -> H_F = 0 and H_U = the bare carrier's free acceleration
    car, _ = beam_carrier([6, 22])
    u = EquipmentUnit("ghost", ["d6"], [50.0], [0.05], [[0.0]], [[0.0]])
    r = solve(CoupledSystem(car, [u], Excitation.base(Flat())), np.geomspace(5, 2000, 200), keep_transfer=True)
    assert np.all(r.h_force == 0)
    np.testing.assert_array_equal(r.h_accel, r.h_free)


def test_massless_equipment_in_the_psd_path():
    """The same oracle through the PSD-only path (no transfer functions kept), where the compiled
    symmetric kernel adds 1 / M~ (Eq. 16): a unit with no mass at all must not divide by zero
    (it did: ZeroDivisionError) and leaves the bare carrier's rms."""
    car, _ = beam_carrier([6, 22])
    u = EquipmentUnit("ghost", ["d6"], [50.0], [0.05], [[0.0]], [[0.0]])
    r = solve(CoupledSystem(car, [u], Excitation.base(Flat())), np.geomspace(5, 2000, 200))
    rms = dict(zip(r.channels.names, r.grms()))
    assert rms["ghost/force/d6"] == 0.0
    assert rms["ghost/accel/d6"] == pytest.approx(rms["ghost/free_accel/d6"], rel=1e-12)


def test_rigid_equipment_is_added_mass():
    # oracle 2b: a unit whose only mode is far above the band (1e8 Hz) is a rigid mass
    # m = 2 kg; the exact solution is the beam with 2 kg added at the node, solved directly.
    dofs = [6, 22]
    car, (K, M, phi, wn, r) = beam_carrier(dofs)
    u = EquipmentUnit.from_modes("rigid", "d22", [(1e8, 2.0, 0.0)])  # undamped: a damper would add 2 xi f/fn
    f = np.geomspace(5, 2000, 300)
    # complete modal base, no residual: exact up to the eigen-data's rounding
    res = solve(CoupledSystem(car, [u], Excitation.base(Flat()), use_residual=False), f, keep_transfer=True)
    Madd = M.copy()
    Madd[22, 22] += 2.0
    C = M @ phi @ np.diag(2 * 0.02 * wn) @ phi.T @ M  # carrier modal damping (same as the modal data)
    ref = []
    for w in 2 * np.pi * f:
        z = np.linalg.solve(K - w**2 * Madd + 1j * w * C, -Madd @ r)
        ref.append(r[dofs] - w**2 * z[dofs])
    # the unit's flexibility contributes (f / 1e8 Hz)^2 <= 4e-10 relative
    np.testing.assert_allclose(res.h_accel[..., 0], np.array(ref), rtol=1e-8, atol=1e-12)


def _beam_case(n_modes=None, with_g=True, spectral_g=False):
    # 10-element clamped beam (20 DOFs) + 6 unit modal DOFs = 26 DOFs assembled
    dofs = [4, 10, 11, 18]  # node 3 w; node 6 w and theta; tip w
    car, (K, M, phi, wn, r) = beam_carrier(dofs, n_modes=n_modes, with_g=with_g, n_el=10)
    if spectral_g:
        # K^-1 from its (complete, mass-normalized) spectral decomposition Phi diag(1/w^2) Phi^T
        car = replace(car, static_compliance=((phi / wn**2) @ phi.T)[np.ix_(dofs, dofs)])
    ua = craig_bampton_unit("A", ["d4"], [35.0, 80.0], np.array([[0.3], [0.2]]), np.array([[0.1]]), 0.03, [4])
    ub = craig_bampton_unit("B", ["d10", "d11"], [50.0, 120.0, 300.0],
                            np.array([[0.4, 0.05], [0.2, -0.03], [0.1, 0.02]]),
                            np.array([[0.2, 0.01], [0.01, 0.005]]), 0.04, [10, 11])
    uc = craig_bampton_unit("C", ["d18"], [60.0], np.array([[0.25]]), np.array([[0.05]]), 0.05, [18])
    return car, [ua, ub, uc], (K, M, phi, wn, r), dofs


@pytest.mark.parametrize("use_residual", [False, True])
def test_full_modal_base_equals_direct_solve(use_residual):
    # oracle 3: complete modal base (20 modes) -> exact up to rounding. With the residual, G is
    # K^-1 from the spectral sum so G_res is zero to rounding (with G = inv(K) it is rounding noise
    # of size cond(K) * eps ~ 1e-9 |G|, which the resonances amplify to ~1e-8; see the next test).
    car, units, (K, M, phi, wn, r), dofs = _beam_case(spectral_g=True)
    f = np.geomspace(5, 2000, 400)
    res = solve(CoupledSystem(car, units, Excitation.base(Flat()), use_residual=use_residual), f, keep_transfer=True)
    acc, frc, modal = direct_solve(K, M, phi, wn, 0.02, r, dofs, units, f)
    scale_a, scale_f = np.abs(acc).max(), np.abs(frc).max()
    assert np.abs(res.h_accel[..., 0] - acc).max() / scale_a < 1e-9
    assert np.abs(res.h_force[..., 0] - frc).max() / scale_f < 1e-9
    # modal-mass accelerations of the 2-DOF unit B (translation + rotation interface)
    psd_b = np.stack([res.channel_psd(f"B/modal/f{i}") for i in (1, 2, 3)], axis=-1)
    ref_b = np.abs(modal[1]) ** 2
    assert np.abs(psd_b - ref_b).max() / ref_b.max() < 1e-9


def test_truncation_error_falls_and_residual_helps():
    # oracle 3, truncated: error in rms interface acceleration vs the direct solve falls as modes
    # are added above the band (mode 12 is at 4.2 kHz, mode 18 at 12 kHz; the band stops at
    # 2 kHz), and the static residual (Eq. 20, G = inv(K)) makes it 17-26x smaller.
    car_full, units, (K, M, phi, wn, r), dofs = _beam_case()
    f = np.geomspace(5, 2000, 600)
    acc, frc, _ = direct_solve(K, M, phi, wn, 0.02, r, dofs, units, f)
    ref_rms = np.sqrt(np.trapezoid(np.abs(acc) ** 2, f, axis=0))
    errs = {True: [], False: []}
    for n in (12, 14, 16, 18):
        car = car_full.truncated(car_full.natural_frequency_hz[n - 1] * 1.0001)
        for use_res in (False, True):
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TruncationWarning)
                res = solve(CoupledSystem(car, units, Excitation.base(Flat()), use_residual=use_res), f,
                            keep_transfer=True)
            rr = np.sqrt(np.trapezoid(np.abs(res.h_accel[..., 0]) ** 2, f, axis=0))
            errs[use_res].append(np.max(np.abs(rr / ref_rms - 1)))
    e_no, e_res = np.array(errs[False]), np.array(errs[True])
    assert np.all(np.diff(e_no) < 0) and np.all(np.diff(e_res) < 0)  # monotone convergence
    # measured: without residual 0.124, 0.072, 0.035, 0.015; with it 7.3e-3, 2.8e-3, 1.3e-3, 6.6e-4
    assert np.all(e_res < 0.1 * e_no)
    assert e_res[-1] < 1e-3


def test_batched_equals_loop():
    # oracle 5: one batched call over 4 samples == 4 separate calls (bit-for-bit up to 1e-13)
    car, units, _, dofs = _beam_case(n_modes=10)
    rng = np.random.default_rng(1)
    fn = car.natural_frequency_hz * rng.uniform(0.9, 1.1, (4, car.n_modes))
    ufreq = units[0].natural_frequency_hz * rng.uniform(0.9, 1.1, (4, 2))
    f = np.geomspace(5, 2000, 200)
    carb = replace(car, natural_frequency_hz=fn, static_compliance=None, residual=car.residual_compliance())
    sb = CoupledSystem(carb, [replace(units[0], natural_frequency_hz=ufreq)] + units[1:], Excitation.base(Flat(0.1)))
    rb = solve(sb, f, check_truncation=False)
    for s in range(4):
        c1 = replace(car, natural_frequency_hz=fn[s], static_compliance=None, residual=car.residual_compliance())
        s1 = CoupledSystem(c1, [replace(units[0], natural_frequency_hz=ufreq[s])] + units[1:],
                           Excitation.base(Flat(0.1)))
        r1 = solve(s1, f, check_truncation=False)
        np.testing.assert_allclose(rb.psd[s], r1.psd, rtol=1e-13, atol=0)


def test_units_and_rms_of_sdof_carrier_alone_is_miles_exact():
    # bare SDOF carrier (no units) under 0.04 g^2/Hz white noise: the exact white-noise rms is
    # sqrt(pi/2 f Q S (1 + 1/Q^2)) ... = sqrt(pi/2 fn S (Q + 1/Q)); a dense grid to 100 fn
    # reproduces it within the tail truncation (~ S * 100 fn beyond, tiny relative to Q).
    fn, xi, s0 = 100.0, 0.05, 0.04
    car = sdof_carrier(2.0, fn, xi)
    f = np.geomspace(0.1, 1e5, 400000)
    sysm = CoupledSystem(car, [], Excitation.base(Flat(s0)))
    r = solve(sysm, f)
    q = 1 / (2 * xi)
    miles_exact = np.sqrt(np.pi / 2 * fn * s0 * (q + 1 / q))
    # the absolute transmissibility tends to 2 xi fn / f at high f: tail beyond 1e5 Hz adds
    # S (2 xi fn)^2 / 1e5 ~ 4e-5 g^2, i.e. 1e-6 relative; the rms below 0.1 Hz is 4e-3 g^2
    grms = r.grms()[0]
    assert abs(grms / miles_exact - 1) < 2e-4


def test_external_force_source_and_coherence():
    # Eq. (22)/(26): a force F at the carrier mass of an SDOF carrier with a unit equals the
    # direct solve; and two fully coherent identical base sources double the amplitude (4x PSD).
    m1, f1, m2, f2, xi = 10.0, 100.0, 5.0, 200.0, 0.05
    car = replace(sdof_carrier(m1, f1, xi), force_shapes=[[1 / np.sqrt(m1)]], force_labels=["F"])
    unit = EquipmentUnit.from_modes("L", "p", [(f2, m2, xi)])
    f = np.geomspace(10, 1000, 100)
    exc = Excitation((Source("force", "F", Flat(1.0)),))
    r = solve(CoupledSystem(car, [unit], exc), f, keep_transfer=True)
    w1, w2 = 2 * np.pi * f1, 2 * np.pi * f2
    k1, k2, c1, c2 = m1 * w1**2, m2 * w2**2, 2 * xi * m1 * w1, 2 * xi * m2 * w2
    ref = []
    for w in 2 * np.pi * f:
        a = np.array([[k1 + k2 - w**2 * m1 + 1j * w * (c1 + c2), -k2 - 1j * w * c2],
                      [-k2 - 1j * w * c2, k2 - w**2 * m2 + 1j * w * c2]])
        x = np.linalg.solve(a, [1.0, 0.0])
        ref.append(-w**2 * x[0])
    np.testing.assert_allclose(r.h_accel[:, 0, 0], ref, rtol=1e-10)
    np.testing.assert_allclose(r.channel_psd("L/accel/p"), np.abs(ref) ** 2 / G0**2, rtol=1e-10)
    # coherence: two identical base sources, fully correlated -> 4x the single-source PSD
    car2 = sdof_carrier(m1, f1, xi)
    one = solve(CoupledSystem(car2, [unit], Excitation.base(Flat())), f)
    two = solve(CoupledSystem(car2, [unit], Excitation((Source("base", "z", Flat()),) * 2,
                                                      coherence=np.ones((2, 2)))), f)
    unc = solve(CoupledSystem(car2, [unit], Excitation((Source("base", "z", Flat()),) * 2)), f)
    np.testing.assert_allclose(two.psd, 4 * one.psd, rtol=1e-12)
    np.testing.assert_allclose(unc.psd, 2 * one.psd, rtol=1e-12)


def test_truncation_warning_without_residual():
    car = sdof_carrier(2.0, 100.0, 0.05, with_g=False)
    with pytest.warns(TruncationWarning, match="1.5 x the top analysis frequency"):
        solve(CoupledSystem(car, [], Excitation.base(Flat())), np.geomspace(10, 2000, 50))


# ----------------------------------------------------------------------------- bad input
def _good_carrier(**kw):
    base = dict(natural_frequency_hz=[100.0, 200.0], damping=[0.02, 0.02], mode_shapes=[[0.3], [0.1]],
                participation=[[1.0], [0.5]], rigid_shapes=[[1.0]], mass_kg=10.0)
    base.update(kw)
    return Carrier(**base)


@pytest.mark.parametrize("kw, match", [
    (dict(natural_frequency_hz=[100.0, -5.0]), r"carrier.natural_frequency_hz: value -5.0 .* expected > 0"),
    (dict(damping=[0.02, -0.1]), r"carrier.damping: value -0.1 .*expected >= 0"),
    (dict(natural_frequency_hz=[100.0, np.nan]), r"carrier.natural_frequency_hz: value nan .*not finite"),
    (dict(mode_shapes=[[0.3], [0.1], [0.2]]), r"carrier.mode_shapes: shape \(3, 1\) has 3 modes"),
    (dict(participation=[[1.0]]), r"carrier.participation: shape \(1, 1\) has 1 modes"),
    (dict(mass_kg=0.0), r"carrier.mass_kg: 0.0; expected a finite mass > 0"),
    (dict(static_compliance=[[-1e-6]]), r"carrier.static_compliance: not positive definite"),
    (dict(static_compliance=[[1e-7]]), r"G_res .*not positive semi-definite"),
    (dict(damping_model="coulomb"), r"carrier.damping_model: 'coulomb'"),
    (dict(participation=[[3.0], [2.0]]), r"total effective mass 13 kg exceeds carrier.mass_kg = 10 kg"),
])
def test_bad_carrier(kw, match):
    with pytest.raises(InputError, match=match):
        _good_carrier(**kw)


def test_bad_compliance_shapes_and_symmetry():
    base = dict(natural_frequency_hz=[100.0], damping=[0.02], mode_shapes=[[0.3, 0.1]],
                participation=[[1.0]], rigid_shapes=[[1.0, 1.0]], mass_kg=10.0)
    with pytest.raises(InputError, match=r"static_compliance: not symmetric"):
        Carrier(**base, static_compliance=[[1e-5, 2e-6], [1e-6, 1e-5]])
    with pytest.raises(ShapeError, match=r"rigid_shapes: shape \(1, 3\)"):
        Carrier(**{**base, "rigid_shapes": [[1.0, 1.0, 1.0]]})


def test_bad_units_and_grid():
    with pytest.raises(InputError, match=r"unit 'X'.total_mass_kg: 1 kg is less than the sum"):
        EquipmentUnit.from_modes("X", "p", [(100, 0.8, 0.02), (200, 0.5, 0.02)], total_mass_kg=1)
    with pytest.raises(InputError, match=r"unit 'X'.effective_mass_kg: value -0.8"):
        EquipmentUnit.from_modes("X", "p", [(100, -0.8, 0.02)])
    with pytest.raises(ShapeError, match=r"unit 'Y'.participation: shape \(1, 1\); expected .*\(..., 1, 2\)"):
        EquipmentUnit("Y", ["a", "b"], [100.0], [0.02], [[1.0]], np.eye(2))
    car = sdof_carrier(2.0, 100.0, 0.05)
    u = EquipmentUnit.from_modes("X", "nope", [(100, 0.8, 0.02)])
    with pytest.raises(InputError, match=r"interface DOF 'nope' is not a carrier DOF"):
        CoupledSystem(car, [u], Excitation.base(Flat()))
    with pytest.raises(InputError, match=r"f\[2\] = 20.0 Hz follows f\[1\] = 30.0 Hz"):
        check_frequency_grid([10.0, 30.0, 20.0])
    with pytest.raises(InputError, match=r"value -1.0; expected finite frequencies > 0"):
        check_frequency_grid([-1.0, 30.0])


def test_compiled_and_numpy_paths_agree_on_metop_case():
    # the fused numba kernel (symmetric path: every DOF carries a 1-DOF unit) and the general LU
    # path (beam case above) against the pure-numpy reference, on a batched MetOp-size model
    pytest.importorskip("numba")
    from impmob_uq.paper_data import metop_like_system

    s = metop_like_system()
    rng = np.random.default_rng(5)
    car = s.carrier
    fn = car.natural_frequency_hz * rng.uniform(0.9, 1.1, (3, car.n_modes))
    sb = replace(s, carrier=replace(car, natural_frequency_hz=fn))
    f = np.geomspace(20, 2000, 300)
    a = solve(sb, f, use_compiled=True)
    b = solve(sb, f, use_compiled=False)
    assert np.max(np.abs(a.psd - b.psd) / np.max(np.abs(b.psd), axis=1, keepdims=True)) < 1e-12
    car2, units, _, _ = _beam_case(n_modes=12)
    s2 = CoupledSystem(car2, units, Excitation.base(Flat()))
    a2 = solve(s2, f, use_compiled=True)
    b2 = solve(s2, f, use_compiled=False)
    # the beam's eigen-data have condition ~3e6 (modes to 17 kHz), so rounding differences of
    # the two orders of operations show up at ~6e-12
    assert np.max(np.abs(a2.psd - b2.psd) / np.max(np.abs(b2.psd), axis=0, keepdims=True)) < 1e-10


def test_damped_residual_for_hysteretic_carrier():
    # Beyond the paper: a hysteretic carrier's truncated modes have stiffness k (1 + j eta), so
    # their static compliance is G_res / (1 + j eta). Oracle: the beam with K (1 + j eta) and the
    # Craig-Bampton units, assembled and solved directly. Measured max rms errors for 12, 14, 16
    # retained modes: real residual 4.6 %, 2.8 %, 1.6 %; damped residual 0.32 %, 0.084 %, 0.032 %.
    eta = 0.05
    car_full, units, (K, M, phi, wn, r), dofs = _beam_case()
    car_h = replace(car_full, damping=np.full(car_full.n_modes, eta), damping_model="hysteretic")
    f = np.geomspace(5, 2000, 600)
    acc = direct_interface_acceleration(K * (1 + 1j * eta), M, np.zeros_like(M), r, dofs, units, f)
    ref = np.sqrt(np.trapezoid(np.abs(acc) ** 2, f, axis=0))
    full = solve(CoupledSystem(car_h, units, Excitation.base(Flat()), use_residual=False), f, keep_transfer=True)
    assert np.abs(full.h_accel[..., 0] - acc).max() / np.abs(acc).max() < 1e-9  # hysteretic Eq. 13 exact
    for n, (lim_real, lim_damped) in zip((12, 14, 16), ((0.06, 0.004), (0.035, 0.0011), (0.02, 0.0005))):
        c = car_h.truncated(car_h.natural_frequency_hz[n - 1] * 1.0001)
        errs = []
        for damped in (False, True):
            res = solve(CoupledSystem(c, units, Excitation.base(Flat()), damped_residual=damped), f, keep_transfer=True)
            rr = np.sqrt(np.trapezoid(np.abs(res.h_accel[..., 0]) ** 2, f, axis=0))
            errs.append(np.max(np.abs(rr / ref - 1)))
        assert errs[0] < lim_real and errs[1] < lim_damped and errs[1] < 0.1 * errs[0]
    # the compiled and numpy paths agree with a complex residual too
    c = car_h.truncated(car_h.natural_frequency_hz[11] * 1.0001)
    s = CoupledSystem(c, units, Excitation.base(Flat()), damped_residual=True)
    a, b = solve(s, f, use_compiled=True), solve(s, f, use_compiled=False)
    assert np.max(np.abs(a.psd - b.psd) / np.max(np.abs(b.psd), axis=0)) < 1e-10


def test_weak_pivot_fallback_gives_the_same_numbers(monkeypatch):
    # force every frequency of the symmetric fast path to be "weak", so that all of them are redone
    # by the pivoted LU (transfer functions and the PSD mode): same numbers as the numpy path
    fused = pytest.importorskip("impmob_uq.physics.fused")
    from impmob_uq.paper_data import metop_like_system

    s = metop_like_system()
    f = np.geomspace(20, 2000, 120)
    ref = solve(s, f, use_compiled=False)
    monkeypatch.setattr(fused, "WEAK_PIVOT_RATIO", 1e300)
    for keep in (False, True):
        r = solve(s, f, use_compiled=True, keep_transfer=keep)
        assert np.max(np.abs(r.psd - ref.psd) / np.max(np.abs(ref.psd), axis=0)) < 1e-12


# ----------------------------------------------------------------------------- channel units
def _rotation_beam_case():
    # the beam of _beam_case; DOF 11 is node 6's rotation theta [rad], DOF 10 its deflection [m]
    car, units, mats, dofs = _beam_case()
    car = replace(car, dof_labels=["d4", "d10", "d11.rx", "d18"])
    ub = replace(units[1], interface_dofs=("d10", "d11.rx"))
    object.__setattr__(ub, "_b", [10, 11])
    return car, [units[0], ub, units[2]], mats, dofs


def test_rotation_dof_channels_carry_rotation_units():
    # Defect 3 of issue 10: a channel on a rotation DOF is an angular acceleration [rad/s^2] or a
    # moment [N m], never g or N. The 2-DOF unit B (deflection + rotation) has modal channels in g.
    car, units, _, _ = _rotation_beam_case()
    assert car.interface_dof_kinds == ("translation", "translation", "rotation", "translation")
    t = solve(CoupledSystem(car, units, Excitation.base(Flat())), np.geomspace(5, 2000, 50)).channels.table
    t = t.set_index("channel")
    assert tuple(t.loc["B/accel/d11.rx", ["psd_unit", "rms_unit"]]) == ("(rad/s^2)^2/Hz", "rad/s^2")
    assert tuple(t.loc["B/force/d11.rx", ["psd_unit", "rms_unit"]]) == ("(N m)^2/Hz", "N m")
    assert tuple(t.loc["B/free_accel/d11.rx", ["psd_unit", "rms_unit"]]) == ("(rad/s^2)^2/Hz", "rad/s^2")
    assert tuple(t.loc["B/accel/d10", ["psd_unit", "rms_unit"]]) == ("g^2/Hz", "g")
    assert tuple(t.loc["B/force/d10", ["psd_unit", "rms_unit"]]) == ("N^2/Hz", "N")
    assert tuple(t.loc["B/modal/f1", ["psd_unit", "rms_unit"]]) == ("g^2/Hz", "g")
    assert t.loc["B/accel/d11.rx", "dof"] == "d11.rx" and t.loc["B/modal/f1", "dof"] == ""


@pytest.mark.parametrize("compiled", [False, True])
def test_rotation_acceleration_is_not_divided_by_g(compiled):
    # Oracle: the assembled beam solved directly (tests/models.py). Under a base input of
    # 1 g^2/Hz = g0^2 (m/s^2)^2/Hz the PSD of a translation is |A|^2 [g^2/Hz] and that of the
    # rotation |A_theta|^2 g0^2 [(rad/s^2)^2/Hz] (A_theta in rad/s^2 per m/s^2 of base input).
    if compiled:
        pytest.importorskip("numba")
    car, units, (K, M, phi, wn, r), dofs = _rotation_beam_case()
    car = replace(car, static_compliance=((phi / wn**2) @ phi.T)[np.ix_(dofs, dofs)])  # G_res = 0
    f = np.geomspace(5, 2000, 200)
    acc, frc, _ = direct_solve(K, M, phi, wn, 0.02, r, dofs, units, f)
    res = solve(CoupledSystem(car, units, Excitation.base(Flat())), f, use_compiled=compiled)
    ch = res.channels
    rot = res.psd[:, ch.index("B", "accel", "d11.rx")]
    np.testing.assert_allclose(rot, np.abs(acc[:, 2]) ** 2 * G0**2, rtol=1e-8)
    np.testing.assert_allclose(res.psd[:, ch.index("B", "accel", "d10")], np.abs(acc[:, 1]) ** 2, rtol=1e-8)
    np.testing.assert_allclose(res.psd[:, ch.index("B", "force", "d11.rx")], np.abs(frc[:, 2]) ** 2 * G0**2,
                               rtol=1e-8)


@pytest.mark.parametrize("compiled", [False, True])
def test_rotation_scaling_in_the_psd_mode_of_the_fused_kernel(compiled):
    # every DOF with a 1-DOF unit (the fused kernel's PSD mode): one unit on node 6's deflection,
    # one on its rotation (participation 0.05 kg^1/2 m, i.e. 2.5e-3 kg m^2 of rotary inertia);
    # oracle as above
    if compiled:
        pytest.importorskip("numba")
    dofs = [10, 11]
    car, (K, M, phi, wn, r) = beam_carrier(dofs, n_el=10)
    car = replace(car, dof_labels=["w6", "w6.ry"], static_compliance=((phi / wn**2) @ phi.T)[np.ix_(dofs, dofs)])
    ut = craig_bampton_unit("T", ["w6"], [70.0], np.array([[0.4]]), np.array([[0.1]]), 0.03, [10])
    ur = craig_bampton_unit("R", ["w6.ry"], [90.0], np.array([[0.05]]), np.array([[1e-3]]), 0.03, [11])
    f = np.geomspace(5, 2000, 200)
    acc, frc, modal = direct_solve(K, M, phi, wn, 0.02, r, dofs, [ut, ur], f)
    res = solve(CoupledSystem(car, [ut, ur], Excitation.base(Flat())), f, use_compiled=compiled)
    ch = res.channels
    np.testing.assert_allclose(res.psd[:, ch.index("T", "accel", "w6")], np.abs(acc[:, 0]) ** 2, rtol=1e-8)
    np.testing.assert_allclose(res.psd[:, ch.index("R", "accel", "w6.ry")], np.abs(acc[:, 1]) ** 2 * G0**2,
                               rtol=1e-8)
    np.testing.assert_allclose(res.psd[:, ch.index("R", "force", "w6.ry")], np.abs(frc[:, 1]) ** 2 * G0**2,
                               rtol=1e-8)
    # the rotation-only unit's modal mass: an angular acceleration, rad/s^2
    np.testing.assert_allclose(res.psd[:, ch.index("R", "modal", mode="f1")], np.abs(modal[1][:, 0]) ** 2 * G0**2,
                               rtol=1e-8)
    assert ch.table.loc[ch.index("R", "modal", mode="f1"), "rms_unit"] == "rad/s^2"


def test_channel_lookup_by_key():
    car, units, _, _ = _rotation_beam_case()
    res = solve(CoupledSystem(car, units[:2], Excitation.base(Flat())), np.geomspace(5, 2000, 30))
    ch = res.channels
    assert ch.names[ch.index("B", "force", "d11.rx")] == "B/force/d11.rx"
    assert ch.names[ch.index("B", "modal", mode="f2")] == "B/modal/f2"
    assert ch.names[ch.index(None, "accel", "d18")] == "d18/accel"  # a carrier DOF without a unit
    assert [ch.names[i] for i in ch.indices(unit="B", quantity="accel")] == ["B/accel/d10", "B/accel/d11.rx"]
    assert [ch.names[i] for i in ch.indices(dof="d4")] == ["A/accel/d4", "A/force/d4", "A/free_accel/d4"]
    np.testing.assert_array_equal(res.channel_psd("B/force/d10"), res.psd[:, ch.index("B", "force", "d10")])
    with pytest.raises(InputError, match=r"channel \(unit='B', quantity='force', dof='d4'\): not an output"):
        ch.index("B", "force", "d4")
    with pytest.raises(InputError, match=r"give mode=<mode label>"):
        ch.index("B", "modal", "d10")
    with pytest.raises(InputError, match=r"channel 'nope': not an output"):
        res.channel_psd("nope")


def test_dof_kind_from_labels_and_explicit():
    base = dict(natural_frequency_hz=[100.0], damping=[0.02], mode_shapes=[[0.3, 0.1, 0.2]],
                participation=[[1.0]], rigid_shapes=[[1.0, 0.0, 1.0]], mass_kg=10.0)
    c = Carrier(**base, dof_labels=["P.z", "P.rx", "RZ"])
    assert c.interface_dof_kinds == ("translation", "rotation", "rotation")
    assert replace(c, dof_labels=["a", "b", "c.ry"]).interface_dof_kinds == ("translation", "translation", "rotation")
    c = Carrier(**base, dof_labels=["a", "b", "c"], dof_kinds=["translation", "rotation", "translation"])
    assert c.interface_dof_kinds == ("translation", "rotation", "translation")
    with pytest.raises(InputError, match=r"carrier.dof_kinds: 'angle'; expected one of"):
        Carrier(**base, dof_kinds=["translation", "angle", "translation"])
    with pytest.raises(ShapeError, match=r"carrier.dof_kinds: 2 kinds given for 3 interface DOFs"):
        Carrier(**base, dof_kinds=["translation", "rotation"])


def test_grms_is_the_runners_trapezoid_sum_bit_for_bit():
    """CoupledResponse.grms() (the nominal's rms in a study's tables) is the same weighted sum as
    the runner's reduction of a sample's PSD (runner.reduction.reduce_psd), bit for bit, and the
    trapezoid rule of np.trapezoid to rounding (1e-14), batched or not."""
    from impmob_uq.paper_data import metop_like_system
    from impmob_uq.physics.spectral import rms as trapezoid_rms
    from impmob_uq.runner import Reduction, RunContext, reduce_psd

    system = metop_like_system()
    f = np.geomspace(20.0, 2000.0, 300)
    r = solve(system, f, check_truncation=False)
    ctx = RunContext(system, (), f, Reduction())
    assert np.array_equal(r.grms(), reduce_psd(ctx, r.psd[None])[0][0])
    np.testing.assert_allclose(r.grms(), trapezoid_rms(f, r.psd, axis=-2), rtol=1e-14)
    from impmob_uq.solver import _trapezoid_rms

    batch = _trapezoid_rms(f, np.stack([r.psd, 4.0 * r.psd]))  # a sample's numbers do not depend on its batch
    assert np.array_equal(batch[0], r.grms()) and np.array_equal(batch[1], 2.0 * r.grms())  # sqrt(4 x) = 2 sqrt(x) exactly
