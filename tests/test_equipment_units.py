"""Equipment units: the unit protocol in the solver, the constrained form for units attached
through a rigid-body transformation, against direct solves of the assembled systems.

Oracles: ``tests/models.py`` (the carrier FE model and the units assembled in physical/Craig-
Bampton form and solved directly, with the feet tied to the unit's reference DOFs by
elimination, not by the solver's Lagrange form), and the plain path of Eqs. (25)-(28).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from impmob_uq.errors import InputError, ShapeError
from impmob_uq.model import CoupledSystem, EquipmentUnit, Excitation
from impmob_uq.solver import solve
from impmob_uq.spectra import FlatSpectrum
from models import AssembledUnit, beam_matrices, direct_solve_units, modal_carrier

F_HZ = np.geomspace(5, 2000, 300)


def _rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def _beam(dofs, labels, n_el=10):
    K, M = beam_matrices(n_el=n_el)
    r = np.zeros(K.shape[0])
    r[0::2] = 1.0
    car, (phi, wn, C) = modal_carrier(K, M, dofs, r, labels)
    return car, K, M, C, r


def _unit_b():
    """2-DOF unit (w, theta) with cross-coupled participation."""
    return EquipmentUnit(name="B", interface_dofs=("n6.z", "n6.ry"), natural_frequency_hz=[50.0, 120.0, 300.0],
                         damping_ratio=0.04, participation=[[0.4, 0.05], [0.2, -0.03], [0.1, 0.02]],
                         residual_mass=[[0.2, 0.01], [0.01, 0.005]])


def _unit_a():
    return EquipmentUnit.from_modes("A", "n3.z", [(35.0, 0.09, 0.03), (80.0, 0.04, 0.03)], residual_mass_kg=0.1)


# ------------------------------------------------------------------------- T = I
def test_identity_attachment_equals_the_plain_solve():
    # oracle 2: a unit with attachment T = I (the saddle-point form, F and q unknowns) has the
    # solution of (I + M~ A_c) H_F = M~ A0: equal to 1e-12 relative (measured 8e-15)
    car, *_ = _beam([4, 10, 11, 18], ["n3.z", "n6.z", "n6.ry", "tip.z"])
    ub = _unit_b()
    ub_t = replace(ub, attachment=np.eye(2), reference_dofs=("B.z", "B.ry"))
    exc = Excitation.base(FlatSpectrum())
    plain = solve(CoupledSystem(car, [_unit_a(), ub], exc), F_HZ, keep_transfer=True, use_compiled=False)
    fused = solve(CoupledSystem(car, [_unit_a(), ub], exc), F_HZ, keep_transfer=True)
    con = solve(CoupledSystem(car, [_unit_a(), ub_t], exc), F_HZ, keep_transfer=True)
    assert _rel(con.h_accel, plain.h_accel) < 1e-12 and _rel(con.h_force, plain.h_force) < 1e-12
    assert _rel(fused.h_accel, plain.h_accel) < 1e-12
    for name in plain.channels.names:  # the plain channels are all there, same PSDs
        assert _rel(con.channel_psd(name), plain.channel_psd(name)) < 1e-12, name
    ch = con.channels
    for ref, dof in (("B.z", "n6.z"), ("B.ry", "n6.ry")):  # T = I: reference point = interface
        assert _rel(con.psd[:, ch.index("B", "ref_accel", ref)], plain.psd[:, ch.index("B", "accel", dof)]) < 1e-12
        assert _rel(con.psd[:, ch.index("B", "ref_force", ref)], plain.psd[:, ch.index("B", "force", dof)]) < 1e-12
    np.testing.assert_allclose(con.h_reference["B"], plain.h_accel[..., 1:3, :], rtol=0, atol=1e-12)


# ------------------------------------------------------------------------- duck-typed unit
class WrappedUnit:
    """The minimal unit of the protocol: only an apparent mass (no modes)."""

    def __init__(self, unit, attachment=None, reference_dofs=None):
        self._u = unit
        self.name = unit.name
        self.interface_dofs = unit.interface_dofs
        self.n_modes = 0
        self.attachment = attachment
        self.reference_dofs = unit.interface_dofs if reference_dofs is None else reference_dofs
        self.total_mass_kg = None
        self.batch_shape = unit.batch_shape

    def apparent_mass_matrix(self, omega):
        return self._u.apparent_mass_matrix(omega)


def test_duck_typed_unit_gives_the_numbers_of_the_unit_it_wraps():
    # the protocol: a unit giving only apparent_mass_matrix (a measured unit) couples like the
    # modal unit whose apparent mass it returns (1e-12; the fused kernel for the modal one),
    # and has no modal channels
    car, *_ = _beam([4, 10, 11, 18], ["n3.z", "n6.z", "n6.ry", "tip.z"])
    exc = Excitation.base(FlatSpectrum())
    ref = solve(CoupledSystem(car, [_unit_a(), _unit_b()], exc), F_HZ)
    duck = solve(CoupledSystem(car, [_unit_a(), WrappedUnit(_unit_b())], exc), F_HZ)
    assert not any(n.startswith("B/modal/") for n in duck.channels.names)
    for name in duck.channels.names:
        assert _rel(duck.channel_psd(name), ref.channel_psd(name)) < 1e-12, name
    assert set(ref.channels.names) - set(duck.channels.names) == {"B/modal/f1", "B/modal/f2", "B/modal/f3"}


def test_a_unit_lacking_the_protocol_is_refused():
    car, *_ = _beam([4, 18], ["n3.z", "tip.z"])

    class Bad:
        name = "X"
        interface_dofs = ("n3.z",)

    with pytest.raises(InputError, match=r"unit 'X' \(Bad\): lacks \['n_modes', 'apparent_mass_matrix'"):
        CoupledSystem(car, [Bad()], Excitation.base(FlatSpectrum()))
    w = WrappedUnit(_unit_a(), attachment=np.ones((2, 1)), reference_dofs=("A.z",))
    with pytest.raises(ShapeError, match=r"unit 'A'.attachment: shape \(2, 1\); expected \(1, 1\)"):
        CoupledSystem(car, [w], Excitation.base(FlatSpectrum()))


# ------------------------------------------------------------------------- two feet on a beam
def _two_foot_case():
    # 10-element clamped beam, x = 0.12 m per element; unit U on feet at nodes 4 and 8 (w only),
    # reference point at x0 = 0.66 m, DOFs (z, ry): w_i = z - ry (x_i - x0) (right-handed ry)
    dofs = [6, 14, 10, 18]  # n4.z, n8.z, n6.z (no unit: bare carrier channel), tip.z (unit A)
    labels = ["n4.z", "n8.z", "n6.z", "tip.z"]
    car, K, M, C, r = _beam(dofs, labels)
    x = 0.12 * np.array([4, 8])
    x0 = 0.66
    T = np.column_stack([np.ones(2), -(x - x0)])
    L = np.array([[0.5, 0.08], [0.3, -0.05], [0.2, 0.03]])
    mb = np.array([[0.3, 0.02], [0.02, 0.01]])
    fn, xi = np.array([45.0, 140.0, 410.0]), 0.03
    u = EquipmentUnit(name="U", interface_dofs=("n4.z", "n8.z"), natural_frequency_hz=fn, damping_ratio=xi,
                      participation=L, residual_mass=mb, attachment=T, reference_dofs=("U.z", "U.ry"))
    a = EquipmentUnit.from_modes("A", "tip.z", [(60.0, 0.0625, 0.05)], residual_mass_kg=0.05)
    asm = [AssembledUnit([6, 14], L, mb, fn, xi, T=T), AssembledUnit([18], [[0.25]], [[0.05]], [60.0], 0.05)]
    return car, [u, a], (K, M, C, r, dofs, asm)


def test_two_foot_unit_on_a_beam_equals_the_direct_solve():
    # oracle 1 (beam): a rigid-based unit on two feet and a 1-DOF unit, complete modal base (20
    # modes): interface accelerations, foot forces, reference motion and resultant, modal masses
    # equal the assembled system solved directly to 1e-9 (measured 4e-10: the beam's eigen-data
    # rounding, as in tests/test_solver.py)
    car, units, (K, M, C, r, dofs, asm) = _two_foot_case()
    res = solve(CoupledSystem(car, units, Excitation.base(FlatSpectrum())), F_HZ, keep_transfer=True)
    ref = direct_solve_units(K, M, C, r, asm, F_HZ)
    assert _rel(res.h_accel[..., 0], ref["accel"][:, dofs]) < 1e-9
    assert _rel(res.h_force[..., 0], ref["force"][:, dofs]) < 1e-9
    assert _rel(res.h_reference["U"][..., 0], ref["ref_accel"][0]) < 1e-9
    ch = res.channels
    g2 = 9.80665**2  # input 1 g^2/Hz: PSDs in g^2/Hz are |H|^2, in (rad/s^2)^2/Hz and N^2/Hz |H|^2 g0^2
    for j, d in enumerate(("U.z", "U.ry")):
        per_g = 1.0 if d == "U.z" else g2
        assert _rel(res.psd[:, ch.index("U", "ref_accel", d)], np.abs(ref["ref_accel"][0][:, j]) ** 2 * per_g) < 1e-9
        assert _rel(res.psd[:, ch.index("U", "ref_force", d)], np.abs(ref["ref_force"][0][:, j]) ** 2 * g2) < 1e-9
    for m in range(3):
        assert _rel(res.psd[:, ch.index("U", "modal", mode=f"f{m + 1}")], np.abs(ref["modal"][0][:, m]) ** 2) < 1e-9
    assert ch.table.set_index("channel").loc["U/ref_force/U.ry", "psd_unit"] == "(N m)^2/Hz"
    assert ch.table.set_index("channel").loc["U/ref_accel/U.ry", "psd_unit"] == "(rad/s^2)^2/Hz"
    # the free accelerations of the bare carrier are unchanged by the units
    assert _rel(res.h_free[..., 0], solve(CoupledSystem(car, [], Excitation.base(FlatSpectrum())), F_HZ,
                                          keep_transfer=True).h_accel[..., 0]) < 1e-12


def test_attached_unit_batched_equals_loop():
    # 3 samples of the unit's frequencies in one batched call == 3 calls (1e-12)
    car, (u, a), _ = _two_foot_case()
    fn = u.natural_frequency_hz * np.array([[0.9], [1.0], [1.15]])
    ub = replace(u, natural_frequency_hz=fn)
    exc = Excitation.base(FlatSpectrum())
    batch = solve(CoupledSystem(car, [ub, a], exc), F_HZ)
    for s in range(3):
        one = solve(CoupledSystem(car, [replace(u, natural_frequency_hz=fn[s]), a], exc), F_HZ)
        assert _rel(batch.psd[s], one.psd) < 1e-12


def test_rank_deficient_attachment_is_refused():
    # two feet at the same point cannot carry the rotation
    with pytest.raises(InputError, match=r"attachment: rank 1 < 2"):
        EquipmentUnit(name="U", interface_dofs=("a.z", "b.z"), natural_frequency_hz=[50.0], damping_ratio=0.02,
                      participation=[[0.1, 0.0]], residual_mass=np.eye(2) * 0.1,
                      attachment=[[1.0, 0.2], [1.0, 0.2]], reference_dofs=("U.z", "U.ry"))
    with pytest.raises(InputError, match=r"reference_dofs: missing"):
        EquipmentUnit(name="U", interface_dofs=("a.z",), natural_frequency_hz=[50.0], damping_ratio=0.02,
                      participation=[[0.1]], residual_mass=[[0.1]], attachment=[[1.0]])


def test_unit_without_modes_and_boundary_stiffness():
    # a unit with no modes is its residual (rigid) mass: 2 kg on the tip == the tip with 2 kg
    # more mass (numpy path, no modal channels), to 1e-9 (measured 5e-10)
    car, K, M, C, r = _beam([18], ["tip.z"])
    rigid = EquipmentUnit(name="R", interface_dofs=("tip.z",), natural_frequency_hz=np.zeros(0), damping_ratio=0.0,
                          participation=np.zeros((0, 1)), residual_mass=[[2.0]])
    assert rigid.n_modes == 0
    res = solve(CoupledSystem(car, [rigid], Excitation.base(FlatSpectrum())), F_HZ, keep_transfer=True)
    assert not any("/modal/" in n for n in res.channels.names)
    ref = direct_solve_units(K, M, C, r, [AssembledUnit([18], np.zeros((0, 1)), [[2.0]], np.zeros(0), 0.0)], F_HZ)
    assert _rel(res.h_accel[..., 0, 0], ref["accel"][:, 18]) < 1e-9


def test_boundary_stiffness_unit_equals_the_direct_solve():
    # a Craig-Bampton-like unit on two boundary DOFs joined by a spring (K_bb = k [[1, -1], [-1, 1]],
    # free-free: a rigid translation stores no energy) with one fixed-interface mode: the apparent
    # mass m_B + L^T L T_n - K_bb / omega^2 (checked against the formula at 3 frequencies to
    # 1e-14), and the coupled solve against the assembled beam + unit to 1e-9 (measured 4e-10)
    car, K, M, C, r = _beam([10, 18], ["n6.z", "tip.z"])
    kbb = 4.0e3 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    L, mb = np.array([[0.3, 0.2]]), np.array([[0.5, 0.0], [0.0, 0.2]])
    cb = EquipmentUnit(name="S", interface_dofs=("n6.z", "tip.z"), natural_frequency_hz=[100.0], damping_ratio=0.02,
                       participation=L, residual_mass=mb, boundary_stiffness=kbb)
    w = 2 * np.pi * np.array([10.0, 100.0, 1000.0])
    wn = 2 * np.pi * 100.0
    tn = (wn**2 + 2j * 0.02 * wn * w) / (wn**2 - w**2 + 2j * 0.02 * wn * w)
    want = mb + L.T @ L * tn[:, None, None] - kbb / w[:, None, None] ** 2
    np.testing.assert_allclose(cb.apparent_mass_matrix(w), want, rtol=1e-14)
    ref = direct_solve_units(K, M, C, r, [AssembledUnit([10, 18], L, mb, [100.0], 0.02, kbb=kbb)], F_HZ)
    res = solve(CoupledSystem(car, [cb], Excitation.base(FlatSpectrum())), F_HZ, keep_transfer=True)
    assert _rel(res.h_accel[..., 0], ref["accel"][:, [10, 18]]) < 1e-9
    assert _rel(res.h_force[..., 0], ref["force"][:, [10, 18]]) < 1e-9


# ------------------------------------------------------------------------- acoustic path
def test_acoustic_path_with_an_attached_and_a_duck_unit_equals_the_force_path():
    # the acoustic path has its own coupling loop: in the k -> 0 limit (c = 1e12 m/s) a diffuse
    # field is a uniform pressure, i.e. one Eq. 22 force with shape integral phi dA. With a
    # three-foot unit (z, rx, ry on z-only plate feet), a duck-typed unit and 2 samples, both
    # paths agree to 1e-9 (the existing oracle of tests/test_acoustic.py, now with these units)
    from impmob_uq.carriers.plate import SimplySupportedPlate
    from impmob_uq.physics.acoustic import AcousticField, SplTable
    from impmob_uq.model import Source

    plate = SimplySupportedPlate.from_first_frequency(1.2, 0.9, 26.8, 116.6)
    pts = {"A.z": (0.3, 0.25), "U.f1.z": (0.7, 0.5), "U.f2.z": (0.95, 0.5), "U.f3.z": (0.8, 0.7)}
    car = plate.carrier(list(pts.values()), list(pts), max_frequency_hz=3000.0, damping=0.03,
                        damping_model="hysteretic", n_terms=100, surface_grid=(12, 9))
    x0, y0 = 0.8, 0.55  # reference point; w = z + rx (y - y0) - ry (x - x0)
    T = np.array([[1.0, y - y0, -(x - x0)] for x, y in list(pts.values())[1:]])
    u = EquipmentUnit(name="U", interface_dofs=("U.f1.z", "U.f2.z", "U.f3.z"),
                      natural_frequency_hz=[[180.0, 420.0], [200.0, 450.0]], damping_ratio=0.03,
                      participation=[[1.1, 0.05, -0.08], [0.6, -0.04, 0.03]],
                      residual_mass=np.diag([0.8, 0.004, 0.005]), attachment=T, reference_dofs=("U.z", "U.rx", "U.ry"))
    a = WrappedUnit(EquipmentUnit.from_modes("A", "A.z", [(253.0, 0.658, 0.025)], total_mass_kg=2.0))
    third = [20, 25, 31.5, 40, 50, 63, 80, 100, 125, 160, 200, 250, 315, 400, 500, 630, 800, 1000, 1250, 1600, 2000]
    spl = SplTable(third, [130.0] * 21, "third_octave")
    src = Source("acoustic", "surface", spl, field=AcousticField(sound_speed_m_s=1e12))
    sysm = CoupledSystem(car, [u, a], Excitation((src,)))
    f = np.geomspace(20.0, 2000.0, 200)
    r_ac = solve(sysm, f)
    fs = (car.surface.mode_shapes @ car.surface.area_m2)[:, None]
    car_f = replace(car, force_shapes=fs, force_labels=("p",))
    r_f = solve(replace(sysm, carrier=car_f, excitation=Excitation((Source("force", "p", spl),))), f)
    assert r_ac.psd.shape == (2, 200, len(r_ac.channels.names)) and r_ac.channels.names == r_f.channels.names
    assert "U/ref_force/U.rx" in r_ac.channels.names
    np.testing.assert_allclose(r_ac.psd, r_f.psd, rtol=1e-9, atol=1e-14 * r_f.psd.max())
