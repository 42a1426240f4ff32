"""Sampled parameter values onto the nominal model (:mod:`impmob_uq.uq.apply`).

* Defect 1 of issue 10: the batched system keeps the nominal's switches (damped residual).
* Defect 2: a complete modal base plus a static compliance leaves a residual of rounding noise;
  the samples must solve as the nominal does.
* The (scope, field) table gives the same numbers as the closed forms of each target.
"""

from dataclasses import replace

import numpy as np
import pytest

from impmob_uq.errors import InputError
from impmob_uq.paper_data import metop_like_system
from impmob_uq.model import CoupledSystem, Excitation
from impmob_uq.solver import solve
from impmob_uq.uq.apply import FIELDS, apply_samples, bind

from test_solver import Flat, _beam_case

F = np.geomspace(5, 2000, 300)


def _hysteretic_beam(n_modes):
    car, units, _, _ = _beam_case()
    car = replace(car, damping=np.full(car.n_modes, 0.05), damping_model="hysteretic")
    return car.truncated(car.natural_frequency_hz[n_modes - 1] * 1.0001), units


def _rel(a, b):
    return np.max(np.abs(a - b) / np.max(np.abs(b), axis=-2, keepdims=True))


@pytest.mark.parametrize("damped", [True, False])
def test_samples_keep_the_damped_residual(damped):
    # Defect 1: nominal-valued samples of a hysteretic carrier (beam cut after 12 modes, 4.2 kHz)
    # must give the nominal solve with the same damped_residual setting, to rounding (1e-12).
    # Before the fix the batch always used the undamped residual: with damped_residual=True the
    # rms of the rotation DOF d11 came out 4.4 % high (22 % at the PSD's worst frequency).
    car, units = _hysteretic_beam(12)
    s = CoupledSystem(car, units, Excitation.base(Flat()), damped_residual=damped)
    b = bind(s, ["k", "A.f1"], ["carrier.stiffness", "unit:A.frequency[1]"], ["factor", "factor"])
    batch, scale = apply_samples(s, b, np.ones((2, 2)))
    assert batch.damped_residual is damped and batch.use_residual
    got = solve(batch, F).psd
    ref = solve(s, F).psd
    other = solve(replace(s, damped_residual=not damped), F).psd
    assert _rel(got, ref[None]) < 1e-12
    assert _rel(other[None], ref[None]) > 1e-3  # the switch matters in this case
    np.testing.assert_array_equal(scale, 1.0)


def test_complete_modal_base_with_compliance_samples_solve():
    # Defect 2: all 20 modes of the beam and G = inv(K): G_res = G - sum phi phi^T / w^2 is
    # rounding noise (4.6e-15 against |G| = 3.6e-4). Judged against itself it looked asymmetric
    # ("carrier.residual: not symmetric (max relative asymmetry 0.00129)") and every sample
    # failed; judged against G it is zero to rounding and the samples equal the nominal solve.
    car, units, _, _ = _beam_case()
    g_res = car.residual_compliance()
    assert np.abs(g_res).max() < 1e-10 * np.abs(car.static_compliance).max()
    s = CoupledSystem(car, units, Excitation.base(Flat()))
    b = bind(s, ["k", "B.q"], ["carrier.stiffness", "unit:B.q[*]"], ["factor", "factor"])
    batch, _ = apply_samples(s, b, np.ones((3, 2)))
    assert _rel(solve(batch, F).psd, solve(s, F).psd[None]) < 1e-12
    # a stiffer structure (k = 1.2) scales G and G_res alike: still accepted
    batch, _ = apply_samples(s, b, np.array([[1.2, 1.0]]))
    np.testing.assert_allclose(batch.carrier.static_compliance[0], car.static_compliance / 1.2, rtol=1e-15)


def test_residual_below_rounding_is_zero():
    # G from the spectral sum of the complete base: G_res is at rounding (<= 1e3 eps |G|): exact zeros
    car, _, _, _ = _beam_case(spectral_g=True)
    assert np.all(car.residual_compliance() == 0)


def test_each_target_applies_its_closed_form():
    # One column per kind of target on the MetOp-like system (viscous carrier, Q = 20 units):
    # the perturbed arrays follow the module docstring's formulas.
    s = metop_like_system()
    names = ["k", "f3", "qall", "shape2", "MEPED.f2", "MEPED.m1", "EPC-A.q", "EPC-A.mb", "DBU.zeta", "lvl", "f1v"]
    targets = ["carrier.stiffness", "carrier.frequency[3]", "carrier.q[*]", "carrier.shape[2]",
               "unit:MEPED.frequency[2]", "unit:MEPED.mass[1]", "unit:EPC-A.q[1]", "unit:EPC-A.residual_mass",
               "unit:DBU.damping[*]", "excitation.level", "carrier.frequency[1]"]
    modes = ["factor", "factor", "value", "factor", "factor", "value", "factor", "factor", "value", "offset_db",
             "value"]
    v = np.array([[1.1, 0.95, 40.0, 1.05, 1.02, 0.7, 1.3, 1.2, 0.03, 1.5, 120.0],
                  [0.9, 1.05, 25.0, 0.97, 0.98, 0.5, 0.8, 0.9, 0.06, -2.0, 110.0]])
    batch, scale = apply_samples(s, bind(s, names, targets, modes), v)
    c0, c = s.carrier, batch.carrier
    k = v[:, 0]
    # carrier: f_n sqrt(k); mode 1 set to 120 / 110 Hz before the factors; mode 3 x 0.95 / 1.05
    np.testing.assert_allclose(c.natural_frequency_hz[:, 0], v[:, 10] * np.sqrt(k), rtol=1e-15)
    np.testing.assert_allclose(c.natural_frequency_hz[:, 2], c0.natural_frequency_hz[2] * v[:, 1] * np.sqrt(k),
                               rtol=1e-15)
    np.testing.assert_allclose(c.natural_frequency_hz[:, 3], c0.natural_frequency_hz[3] * np.sqrt(k), rtol=1e-15)
    np.testing.assert_allclose(c.damping, np.broadcast_to((0.5 / v[:, 2])[:, None], c.damping.shape), rtol=1e-15)
    np.testing.assert_allclose(c.mode_shapes[:, 1], c0.mode_shapes[1] * v[:, 3:4], rtol=1e-15)
    np.testing.assert_allclose(c.mode_shapes[:, 0], np.broadcast_to(c0.mode_shapes[0], (2, c0.n_dof)), rtol=0)
    np.testing.assert_allclose(c.residual, c0.residual_compliance()[None] / k[:, None, None], rtol=1e-15)
    u0 = {u.name: u for u in s.units}
    u = {x.name: x for x in batch.units}
    # MEPED: f2 x factor; mode 1's effective mass set to 0.7 / 0.5 kg, the residual mass takes up
    # the change (total mass kept): m_B = 1.6432 + (0.658 - m1)
    np.testing.assert_allclose(u["MEPED"].natural_frequency_hz[:, 1], 312.0 * v[:, 4], rtol=1e-15)
    np.testing.assert_allclose(u["MEPED"].participation[:, 0, 0] ** 2, v[:, 5], rtol=1e-14)
    mb0 = u0["MEPED"].residual_mass[0, 0]
    np.testing.assert_allclose(u["MEPED"].residual_mass[:, 0, 0], mb0 + 0.658 - v[:, 5], rtol=1e-14)
    assert mb0 == pytest.approx(1.6432)
    # EPC-A: Q x factor -> xi / factor (xi = 1 / 40 at Q = 20); residual mass x factor
    np.testing.assert_allclose(u["EPC-A"].damping_ratio[:, 0], 0.025 / v[:, 6], rtol=1e-15)
    np.testing.assert_allclose(u["EPC-A"].residual_mass[:, 0, 0], u0["EPC-A"].residual_mass[0, 0] * v[:, 7],
                               rtol=1e-15)
    np.testing.assert_allclose(u["DBU"].damping_ratio[:, 0], v[:, 8], rtol=0)
    # level: +1.5 dB -> x 10^0.15 = 1.41254, -2 dB -> x 0.63096
    np.testing.assert_allclose(scale, [1.4125375446227544, 0.6309573444801932], rtol=1e-15)
    # pinned from the if/elif implementation this table replaced (same arrays, bit for bit)
    assert u["MEPED"].residual_mass[0, 0, 0] == 1.6012000000000004
    assert u["EPC-A"].damping_ratio[0, 0] == 0.019230769230769232
    assert c.natural_frequency_hz[1, 1] == 150.6509077304216


def test_modes_each_field_accepts():
    s = metop_like_system()
    assert set(FIELDS) == {("carrier", f) for f in ("stiffness", "frequency", "damping", "q", "shape")} | {
        ("unit", f) for f in ("frequency", "damping", "q", "mass", "residual_mass", "rigid_mass", "inertia", *[f"mass_{d}" for d in ("x", "y", "z", "rx", "ry", "rz")], *[f"cg_{a}" for a in "xyz"], *[f"inertia_{a}{a}" for a in "xyz"])} | {("excitation", f) for f in ("level", "acoustic_level", "sound_speed")}
    with pytest.raises(InputError, match=r"carrier.shape takes mode 'factor', not 'value'"):
        bind(s, ["x"], ["carrier.shape[1]"], ["value"])
    with pytest.raises(InputError, match=r"carrier.stiffness takes mode 'factor', not 'value'"):
        bind(s, ["x"], ["carrier.stiffness"], ["value"])
    with pytest.raises(InputError, match=r"'offset_db' applies to excitation.level only"):
        bind(s, ["x"], ["unit:MEPED.frequency[1]"], ["offset_db"])
    with pytest.raises(InputError, match=r"field 'stiffnes' unknown for carrier"):
        bind(s, ["x"], ["carrier.stiffnes"], ["factor"])
