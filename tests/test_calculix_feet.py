"""Issue #11, oracle 4: a rigid box on four feet with internal spring-masses on the MetOp-like panel.

The coupled CalculiX run (:func:`impmob_uq.fe.reference_feet.coupled_feet_frf_calculix`: the box
a ``*RIGID BODY`` of point masses with z-only feet springs and spring-mass-dashpot modes) against
the impedance/mobility solve with the carrier from CalculiX at the four foot nodes
(:func:`impmob_uq.fe.carrier.compute_carrier`) and the box as an effective-mass unit on feet
(:meth:`BoxOnFeet.unit`, rigid-body transformation). The tests without ``ccx`` check the pieces
against closed forms (point masses, participation, residual mass, the deck and its parser).
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from impmob_uq.equipment.rigid import RigidBody
from impmob_uq.errors import FEError, InputError
from impmob_uq.fe.panel import SandwichPanel
from impmob_uq.fe.reference_feet import (
    BoxOnFeet,
    BoxOscillator,
    _ssd_force_blocks,
    equivalent_point_masses,
    feet_deck,
)

HAVE_CCX = shutil.which("ccx") is not None
needs_ccx = pytest.mark.skipif(not HAVE_CCX, reason="CalculiX 'ccx' not on PATH (apt-get install calculix-ccx)")

#: a 6 kg box 0.4 x 0.2 x 0.16 m (uniform: J = m/12 (b^2 + c^2) about the CG), CG off the
#: reference point and 8 cm above the panel; 2 kg at 300 Hz on the reference point and 1.2 kg at
#: 520 Hz off it (so that mode also rocks the box); feet on corner nodes of the 12 x 9 mesh
BOX_MASS = 6.0
BOX_DIMS = (0.4, 0.2, 0.16)


def _box() -> BoxOnFeet:
    a, b, c = BOX_DIMS
    m = BOX_MASS
    body = RigidBody(m, [0.52, 0.41, 0.08], [m / 12 * (b**2 + c**2), m / 12 * (a**2 + c**2), m / 12 * (a**2 + b**2)])
    feet = {"f1": (0.3, 0.3), "f2": (0.7, 0.3), "f3": (0.7, 0.5), "f4": (0.3, 0.5)}
    osc = [BoxOscillator("m1", 300.0, 2.0, 0.025, (0.5, 0.4)), BoxOscillator("m2", 520.0, 1.2, 0.025, (0.6, 0.45))]
    return BoxOnFeet("BOX", (0.5, 0.4), feet, body, osc)


def _panel() -> SandwichPanel:
    return SandwichPanel.from_first_frequency(1.2, 0.9, 26.8, 116.6, 0.02, loss_factor=0.04,
                                              n_elements_x=12, n_elements_y=9)


# --------------------------------------------------------------------------- no FE solver
def test_point_masses_have_the_mass_cg_and_inertia_of_the_box():
    box = _box()
    pm = equivalent_point_masses(box.body)
    x = np.array([p for p, _ in pm])
    m = np.array([w for _, w in pm])
    assert m.sum() == pytest.approx(BOX_MASS, rel=1e-14)
    np.testing.assert_allclose(m @ x / m.sum(), box.body.cg_m, atol=1e-14)
    d = x - box.body.cg_m
    j = sum(w * (di @ di * np.eye(3) - np.outer(di, di)) for w, di in zip(m, d))
    # the box's J = m/12 (b^2 + c^2), ... exactly
    np.testing.assert_allclose(j, box.body.inertia_kg_m2, rtol=1e-12, atol=1e-15)
    with pytest.raises(InputError, match="diagonal inertia"):
        equivalent_point_masses(RigidBody(1.0, [0, 0, 0], [[1.0, 0.1, 0], [0.1, 1.0, 0], [0, 0, 1.0]]))


def test_unit_on_feet_participation_residual_and_single_point_model():
    box = _box()
    u = box.unit()
    assert u.interface_dofs == ("BOX.f1.z", "BOX.f2.z", "BOX.f3.z", "BOX.f4.z")
    assert u.reference_dofs == ("BOX.z", "BOX.rx", "BOX.ry")
    # attachment: z_foot = z0 + (y - y0) rx - (x - x0) ry
    np.testing.assert_allclose(u.attachment, [[1, -0.1, 0.2], [1, -0.1, -0.2], [1, 0.1, -0.2], [1, 0.1, 0.2]],
                               atol=1e-12)
    # mode m2 at (0.6, 0.45): L = sqrt(1.2) [1, 0.05, -0.1] over (z, rx, ry)
    np.testing.assert_allclose(u.participation[1], np.sqrt(1.2) * np.array([1.0, 0.05, -0.1]), rtol=1e-12)
    # the residual mass is the box's own rigid mass on (z, rx, ry): the oscillators' masses are
    # points in the plane of the feet, all in their modes
    mb = box.body.mass_matrix(box.reference_xyz)[np.ix_([2, 3, 4], [2, 3, 4])]
    np.testing.assert_allclose(u.residual_mass, mb, rtol=1e-12, atol=1e-15)
    assert u.rigid_mass[0, 0] == pytest.approx(BOX_MASS + 3.2)
    one = box.single_point_unit()
    assert one.interface_dofs == ("BOX.z",)
    assert float(one.residual_mass[0, 0]) == pytest.approx(BOX_MASS)
    np.testing.assert_allclose(one.participation[:, 0] ** 2, [2.0, 1.2])


def test_bad_box_input():
    body = _box().body
    with pytest.raises(InputError, match="at least 3"):
        BoxOnFeet("B", (0.5, 0.4), {"a": (0.3, 0.3), "b": (0.7, 0.3)}, body)
    with pytest.raises(InputError, match="mass_kg"):
        BoxOscillator("m", 300.0, 0.0, 0.02, (0.5, 0.4))
    with pytest.raises(InputError, match="position_m"):
        BoxOscillator("m", 300.0, 1.0, 0.02, (0.5, 0.4, 0.0))


def test_deck_ties_the_box_and_loads_every_mass():
    from impmob_uq.fe.carrier import interface_nodes

    panel, box = _panel(), _box()
    nodes = interface_nodes(panel, box.foot_points())
    deck, info = feet_deck(panel, nodes, box, 20.0, 1000.0, 3000.0, 50)
    assert f"*RIGID BODY, NSET=NBOX, REF NODE={info['ref']}, ROT NODE={info['rot']}" in deck
    assert f"{info['ref']}, 1, 2" in deck and f"{info['rot']}, 3, 3" in deck
    # the -m loads of the relative formulation: the box's six point masses and the two oscillators
    cl = deck.split("*CLOAD\n")[1].split("*NODE PRINT")[0].splitlines()
    loads = [float(s.split(",")[2]) for s in cl]
    assert len(loads) == 6 + 2
    assert sum(loads) == pytest.approx(-(BOX_MASS + 3.2), rel=1e-12)
    # one z-only foot spring per foot, panel node to the box's foot node
    for label, node in nodes.items():
        assert f", {node}, {info['feet'][label]}" in deck


def test_force_block_parser():
    head = " P A R T I C I P A T I O N   F A C T O R S   F O R   F R E Q U E N C Y    0.2E+02 (CYCLES/TIME)\n"
    blk = " forces (fx,fy,fz) for set N and time  0.2E+02\n\n       7  0.0E+00  0.0E+00  {v}\n\n"
    text = head + blk.format(v="1.5E+00") + blk.format(v="-2.5E-01")
    out = _ssd_force_blocks(text)
    assert len(out) == 1 and out[0][7][2] == pytest.approx(1.5 - 0.25j)
    with pytest.raises(FEError, match="force blocks"):
        _ssd_force_blocks(head + blk.format(v="1.0"))


# --------------------------------------------------------------------------- real CalculiX runs
def _rms(f, h):
    return np.sqrt(np.trapezoid(np.abs(h) ** 2, f, axis=0))


@pytest.fixture(scope="module")
def feet_runs():
    from impmob_uq.fe.reference_feet import feet_validation

    box = _box()
    v = feet_validation(_panel(), box, 20.0, 1000.0)
    return box, v.carrier, v.fe, v.fe_single, v


@pytest.mark.calculix
@pytest.mark.slow
@needs_ccx
def test_box_on_four_feet_matches_coupled_calculix(feet_runs):
    from impmob_uq.fe.reference_feet import impmob_feet_frf

    box, carrier, fe, _, v = feet_runs
    unit = box.unit()
    # quasi-static limit: the box follows the base (|A/A0| -> 1, plus the panel's static sag at 20 Hz)
    assert fe.ref_accel[0, 0].real == pytest.approx(1.0, abs=0.1)
    # the foot forces carry the box: their sum is its mass times its acceleration at 20 Hz
    assert fe.foot_force[0].sum().real == pytest.approx((BOX_MASS + 3.2) * fe.ref_accel[0, 0].real, rel=0.01)
    ref_fe, force_fe = _rms(fe.f_hz, fe.ref_accel), _rms(fe.f_hz, fe.foot_force)
    err = {}
    for trunc, residual in ((3000.0, True), (1000.0, False)):
        ref, force, _ = impmob_feet_frf(carrier.truncated(trunc), unit, fe.f_hz, use_residual=residual)
        err[(trunc, residual)] = (_rms(fe.f_hz, ref) / ref_fe - 1, _rms(fe.f_hz, force) / force_fe - 1)
    # carrier modes to 3x the top frequency + damped residual: within 1 % rms on z, rx, ry of the
    # box and on each foot force (measured -0.06, -0.73, -0.46 % and +0.01, -0.02, +0.06, -0.04 %)
    e_ref, e_force = err[(3000.0, True)]
    assert np.all(np.abs(e_ref) < 0.01), e_ref
    assert np.all(np.abs(e_force) < 0.01), e_force
    # modes to the top frequency without the residual: the rocking is far off (measured rx -34.5 %,
    # foot f1 -48.8 %: the box on four stiff feet feels the panel's local compliance)
    e_ref_t, e_force_t = err[(1000.0, False)]
    assert np.max(np.abs(e_ref_t)) > 0.05 and np.max(np.abs(e_force_t)) > 0.05
    # the FE's foot forces against the box's own dynamics on the FE's motion (T^T F = M~ q):
    # the resultant z force and rx, ry moments within 1 % rms (measured -0.08, -0.07, -0.08 %)
    mt = unit.apparent_mass_matrix(2 * np.pi * fe.f_hz)
    res_q = np.einsum("fij,fj->fi", mt, fe.ref_accel)
    res_f = fe.foot_force @ unit.attachment
    np.testing.assert_allclose(_rms(fe.f_hz, res_f), _rms(fe.f_hz, res_q), rtol=0.01)
    # the table (README): the converged column within 1 % on every quantity, also the single-point
    # model's own run
    t = v.table
    assert len(t) == 3 + 4 + 1
    assert t["3x + damped res"].abs().max() < 1.0
    # the carrier of fe.user_deck (participation factors from a steady-state gravity step): within
    # 1 % too (measured at most 0.53 %, foot f1; 0.28 % on rx)
    assert t["3x + damped res, deck carrier"].abs().max() < 1.0
    np.testing.assert_allclose(t["3x + damped res"][:7], 100 * np.concatenate([e_ref, e_force]), atol=1e-9)


@pytest.mark.calculix
@pytest.mark.slow
@needs_ccx
def test_single_point_model_of_the_same_box(feet_runs):
    from impmob_uq.fe.reference_feet import impmob_feet_frf

    box, carrier, fe, fe1, v = feet_runs
    i = list(fe1.dof_labels).index("BOX.z")
    ref1, _, _ = impmob_feet_frf(carrier, box.single_point_unit(), fe1.f_hz)
    # the single-point model against its own coupled CalculiX run: within 1 % (measured 0.17 %)
    assert _rms(fe1.f_hz, ref1[:, 0]) == pytest.approx(_rms(fe1.f_hz, fe1.h_accel[:, i]), rel=0.01)
    # what the feet change: the box rocks (rx, ry) and its z motion differs by more than 5 %
    z_feet, z_one = _rms(fe.f_hz, fe.ref_accel[:, 0]), _rms(fe1.f_hz, fe1.h_accel[:, i])
    assert abs(z_feet / z_one - 1) > 0.05
    c = v.feet_vs_single.set_index("quantity")
    assert c.loc["reference z acceleration", "feet_calculix"] == pytest.approx(z_feet)
    # impedance/mobility shows the same change as CalculiX (within 1 %)
    for q in ("reference z acceleration", "total z force on the unit"):
        assert c.loc[q, "feet_impmob"] / c.loc[q, "single_point_impmob"] == pytest.approx(
            c.loc[q, "feet_calculix"] / c.loc[q, "single_point_calculix"], rel=0.01)


@pytest.mark.calculix
@pytest.mark.slow
@needs_ccx
def test_rigid_body_over_the_panel_foot_nodes_moves_the_box_the_same(feet_runs):
    from impmob_uq.fe.reference_feet import coupled_feet_frf_calculix

    box, _, fe, _, _ = feet_runs
    rb = coupled_feet_frf_calculix(_panel(), box, 20.0, 1000.0, extra_points={"BOX.z": box.reference_m},
                                   modes_max_hz=6000.0, points_per_interval=6, foot_tie="rigid_body")
    assert rb.foot_force is None
    # the panel's foot nodes in the *RIGID BODY, or z-only 1e12 N/m springs to the box's own foot
    # nodes: the same coupled frequencies and box motion (measured 1e-4 rms at most, on rx)
    np.testing.assert_allclose(rb.coupled_frequency_hz[:10], fe.coupled_frequency_hz[:10], rtol=1e-5)
    np.testing.assert_allclose(_rms(rb.f_hz, rb.ref_accel), _rms(fe.f_hz, fe.ref_accel), rtol=5e-4)
