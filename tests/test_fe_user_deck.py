"""The analyst's own CalculiX deck as the carrier (impmob_uq.fe.user_deck, issue #14).

Oracles: Euler-Bernoulli closed forms of a clamped steel cantilever (frequencies, effective
masses, the sign of the participation factors, static compliance), the same physics through the
modal sum, and the validated panel bridge (fe/carrier.compute_carrier) on the deck it writes
itself. Deck reading and interface errors need no solver.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.errors import FEError, InputError
from impmob_uq.fe.user_deck import InterfacePoint, build_deck_carrier, read_deck, resolve_interface

DATA = Path(__file__).parent / "data" / "fe_deck"
BEAM = DATA / "cantilever.inp"
TIP_BODY = DATA / "cantilever_tip_body.inp"
HAVE_CCX = shutil.which("ccx") is not None
needs_ccx = pytest.mark.skipif(not HAVE_CCX, reason="CalculiX 'ccx' not on PATH (apt-get install calculix-ccx)")

# the cantilever of tests/data/fe_deck/cantilever.inp: steel, 1 m, 20 mm (z) x 10 mm (y)
E, RHO, L = 2.1e11, 7800.0, 1.0
AREA = 0.02 * 0.01
MASS = RHO * AREA * L  # 1.56 kg
EI_Z = E * 0.01 * 0.02**3 / 12  # bending in the x-z plane (motion along z)
EI_Y = E * 0.02 * 0.01**3 / 12  # bending in the x-y plane (motion along y)
BETA_L = np.array([1.875104069, 4.694091133, 7.854757438, 10.99554073])
#: Euler-Bernoulli effective-mass fractions of a cantilever's first four modes
MEFF_FRACTION = np.array([0.6131, 0.1883, 0.0647, 0.0331])


def _cantilever_hz(ei, n):
    return BETA_L[:n] ** 2 / (2 * np.pi * L**2) * np.sqrt(ei / (RHO * AREA))


# --------------------------------------------------------------------------- no solver
def test_read_deck_inlines_includes_and_reads_sets():
    m = read_deck(TIP_BODY)  # includes cantilever.inp, which includes cantilever_mesh.inp
    assert [p.name for p in m.files] == ["cantilever_tip_body.inp", "cantilever.inp", "cantilever_mesh.inp"]
    assert len(m.nodes) == 65 + 2 and m.element_types == {"B32": 32}
    assert m.node_sets["NMID"] == [33] and m.node_sets["NTIPBODY"] == [63, 64, 65]
    assert m.rigid_bodies == [{"nset": "NTIPBODY", "elset": "", "ref": 1001, "rot": 1002}]
    assert m.nodes[33] == pytest.approx((0.5, 0.0, 0.0))
    assert "*INCLUDE" not in m.text.upper()


def test_interface_by_node_set_and_position():
    m = read_deck(BEAM)
    r = resolve_interface(m, [InterfacePoint("MID", node_set="nmid"),
                              InterfacePoint("TIP", position_m=(1.0004, 0, 0), dofs=("y", "z"))])
    assert [x.node for x in r] == [33, 65]
    assert r[1].distance_m == pytest.approx(4e-4)


def test_point_off_the_mesh_names_the_closest_node_and_distance():
    m = read_deck(BEAM)
    with pytest.raises(InputError, match=r"'TIP'.*off the mesh.*closest node is 65 .* 0\.05 m away"):
        resolve_interface(m, [InterfacePoint("TIP", position_m=(1.05, 0, 0))])


def test_missing_node_set_and_unknown_node():
    m = read_deck(BEAM)
    with pytest.raises(InputError, match=r"node_set: 'NOPE' is not a \*NSET"):
        resolve_interface(m, [InterfacePoint("A", node_set="NOPE")])
    with pytest.raises(InputError, match=r"node: 999 is not a node"):
        resolve_interface(m, [InterfacePoint("A", node=999)])
    with pytest.raises(InputError, match=r"holds 65 nodes; expected one node"):
        resolve_interface(m, [InterfacePoint("A", node_set="NBEAM")])


def test_rotation_at_a_beam_node_is_refused_with_the_recipe():
    m = read_deck(BEAM)
    with pytest.raises(InputError, match=r"rotations \['ry'\] at node 65 \(B32\).*RIGID BODY"):
        resolve_interface(m, [InterfacePoint("TIP", node=65, dofs=("z", "ry"))])
    r = resolve_interface(read_deck(TIP_BODY), [InterfacePoint("TIP", node=1001, dofs=("z", "ry"))])
    assert r[0].rot_node == 1002


def test_bad_points_and_decks(tmp_path):
    with pytest.raises(InputError, match="exactly one of"):
        InterfacePoint("A", node=3, position_m=(0, 0, 0))
    with pytest.raises(InputError, match="dofs"):
        InterfacePoint("A", node=3, dofs=("z", "w"))
    with pytest.raises(InputError, match="not found"):
        read_deck(tmp_path / "none.inp")
    deck = tmp_path / "stepped.inp"
    deck.write_text(BEAM.read_text().replace("cantilever_mesh.inp", str(DATA / "cantilever_mesh.inp"))
                    + "*STEP\n*STATIC\n*END STEP\n")
    with pytest.raises(InputError, match=r"\*STEP found; expected the model definition only"):
        read_deck(deck)
    deck.write_text("*INCLUDE, INPUT=missing_mesh.inp\n")
    with pytest.raises(InputError, match="missing_mesh.inp' not found"):
        read_deck(deck)


# --------------------------------------------------------------------------- CalculiX
@pytest.fixture(scope="module")
def beam_carrier():
    return build_deck_carrier(BEAM, [InterfacePoint("TIP", position_m=(1, 0, 0), dofs=("y", "z")),
                                     InterfacePoint("MID", node_set="NMID", dofs=("z",))],
                              500.0, directions=("x", "y", "z"), damping=0.01)


@pytest.mark.calculix
@needs_ccx
def test_cantilever_frequencies_against_euler_bernoulli(beam_carrier):
    car, rep = beam_carrier
    assert car.dof_labels == ("TIP.y", "TIP.z", "MID.z") and car.direction_labels == ("x", "y", "z")
    ly, lz = car.participation[:, 1], car.participation[:, 2]
    fy = car.natural_frequency_hz[np.abs(ly) > 1e-3]
    fz = car.natural_frequency_hz[np.abs(lz) > 1e-3]
    # 32 B32 beams (expanded to C3D20R): within 0.5 % of Euler-Bernoulli in both planes for
    # every mode below 500 Hz (5 in y, 3 in z; measured +0.36..+0.42 % in y, -0.2..+0.2 % in z)
    np.testing.assert_allclose(fy[:4], _cantilever_hz(EI_Y, 4), rtol=5e-3)
    np.testing.assert_allclose(fz[:3], _cantilever_hz(EI_Z, 3), rtol=5e-3)
    assert rep.n_modes == 8 and rep.nev > rep.n_modes  # the band is complete


@pytest.mark.calculix
@needs_ccx
def test_cantilever_effective_masses_and_participation_sign(beam_carrier):
    car, rep = beam_carrier
    lz = car.participation[:, 2]
    zmodes = np.flatnonzero(np.abs(lz) > 1e-3)
    # effective masses: Euler-Bernoulli fractions of rho A L = 1.56 kg within 1.5 % (the FE
    # model's 3-D root clamp holds a little of the mass)
    np.testing.assert_allclose(lz[zmodes] ** 2, MEFF_FRACTION[:3] * MASS, rtol=0.015)
    # sign convention L = phi^T M r: for the normalized cantilever mode, L_n phi_n(tip) has the
    # sign (-1)^(n+1) (the integral of W_n is positive, W_n(L) = 2 (-1)^(n+1))
    tip = car.mode_shapes[zmodes, 1]
    assert list(np.sign(lz[zmodes] * tip)) == [1.0, -1.0, 1.0]
    # the carrier mass is rho A L (EMAS of the elements); kept + residual make it up per direction
    assert rep.mass_kg == pytest.approx(MASS, rel=1e-6) and car.mass_kg == rep.mass_kg
    assert rep.centre_of_gravity_m == pytest.approx((0.5, 0.0, 0.0), abs=1e-9)
    for d in "xyz":
        assert rep.rigid_mass_kg[d] == rep.mass_kg
        assert rep.kept_fraction[d] + rep.residual_fraction[d] == pytest.approx(1.0)
    assert rep.kept_fraction["x"] < 1e-6  # first axial mode at ~1300 Hz, above the band
    assert rep.kept_fraction["z"] == pytest.approx(MEFF_FRACTION[:3].sum(), rel=0.015)
    assert rep.normalization_error < 1e-5
    # static response of the tip to unit base acceleration along z: the modal sum
    # sum phi L / omega^2 equals q L^4 / (8 EI) with q = rho A (the 4th z mode adds 1e-4)
    w = np.sum(car.mode_shapes[:, 1] * lz / (2 * np.pi * car.natural_frequency_hz) ** 2)
    assert w == pytest.approx(RHO * AREA * L**4 / (8 * EI_Z), rel=6e-3)
    np.testing.assert_array_equal(car.rigid_shapes, [[0, 0, 0], [1, 0, 0], [0, 1, 1]])


@pytest.mark.calculix
@needs_ccx
def test_cantilever_static_compliance_against_closed_form(beam_carrier):
    car, rep = beam_carrier
    g = car.static_compliance
    # tip y: L^3/(3 EI_y); tip z: L^3/(3 EI_z); mid z: (L/2)^3/(3 EI_z); tip-mid: 5 L^3/(48 EI_z);
    # the FE beam is 0.3-0.6 % stiffer (3-D root clamp)
    assert g[0, 0] == pytest.approx(L**3 / (3 * EI_Y), rel=1e-2)
    assert g[1, 1] == pytest.approx(L**3 / (3 * EI_Z), rel=1e-2)
    assert g[2, 2] == pytest.approx(L**3 / (24 * EI_Z), rel=1e-2)
    assert g[1, 2] == pytest.approx(5 * L**3 / (48 * EI_Z), rel=1e-2)
    assert abs(g[0, 1]) < 1e-6 * g[0, 0]  # the two planes are uncoupled
    assert rep.compliance_asymmetry < 1e-6 and rep.compliance_eigenvalues[0] > 0


@pytest.mark.calculix
@needs_ccx
def test_rotation_at_a_rigid_body_reference_node():
    a, c = 1 - 1 / 32, 1 / 32  # elastic length, rigid tip element
    car, rep = build_deck_carrier(TIP_BODY, [InterfacePoint("TIP", node=1001, dofs=("z", "ry"))], 500.0,
                                  directions=("z", "ry"), damping=0.01)
    assert car.dof_labels == ("TIP.z", "TIP.ry") and rep.rot_nodes == {"TIP": 1002}
    g = car.static_compliance
    # elastic cantilever of length a with a rigid arm c to the tip (closed form, within 1 %):
    # G_thth = a/EI, G_w_th = -(a^2/2 + a c)/EI (positive ry tips +z toward +x), G_ww from both
    assert g[1, 1] == pytest.approx(a / EI_Z, rel=1e-2)
    assert g[0, 1] == pytest.approx(-(a * a / 2 + a * c) / EI_Z, rel=1e-2)
    assert g[0, 0] == pytest.approx((a**3 / 3 + c * a * a / 2 + c * (a * a / 2 + c * a)) / EI_Z, rel=1e-2)
    # base rotation about y through the origin: the tip moves -x in z and turns by 1; the rigid-body
    # inertia about y is rho A (L^3 / 3 + L h^2 / 12) (h = 20 mm along z); the first z mode holds
    # 0.6131 * 1.56 kg of the z mass and its ry participation is -int x m phi
    np.testing.assert_array_equal(car.rigid_shapes, [[1, 0], [-1, 1]])
    assert rep.rigid_mass_kg["ry"] == pytest.approx(RHO * AREA * (L**3 / 3 + L * 0.02**2 / 12), rel=1e-6)
    assert 0.99 < rep.kept_fraction["ry"] <= 1.0
    # the rotation about the beam axis of three collinear nodes is undetermined: refused
    with pytest.raises(FEError, match=r"not positive definite.*TIP\.rx"):
        build_deck_carrier(TIP_BODY, [InterfacePoint("TIP", node=1001, dofs=("z", "rx"))], 500.0,
                           directions=("z",), damping=0.01)


@pytest.mark.calculix
@needs_ccx
def test_deck_errors_surface_clearly(tmp_path):
    mesh = str(DATA / "cantilever_mesh.inp")
    good = BEAM.read_text().replace("cantilever_mesh.inp", mesh)
    deck = tmp_path / "bad.inp"
    # a card CalculiX refuses: its text is in the error
    deck.write_text(good.replace("*DENSITY", "*DENSITTY"))
    with pytest.raises(FEError, match="DENSITTY"):
        build_deck_carrier(deck, [InterfacePoint("TIP", node=65)], 500.0, damping=0.01)
    # zero mass in a base direction: every node held along x
    deck.write_text(good + "*BOUNDARY\nNBEAM, 1, 1\n")
    with pytest.raises(InputError, match=r"directions: 'x'.*zero mass"):
        build_deck_carrier(deck, [InterfacePoint("TIP", node=65)], 500.0, directions=("x", "z"), damping=0.01)
    # no damping given and none in the deck
    with pytest.raises(InputError, match="damping: not given"):
        build_deck_carrier(BEAM, [InterfacePoint("TIP", node=65)], 500.0)
    with pytest.raises(InputError, match="max_frequency_hz"):
        build_deck_carrier(BEAM, [InterfacePoint("TIP", node=65)], -1.0, damping=0.01)


@pytest.mark.calculix
@pytest.mark.slow
@needs_ccx
def test_panel_deck_gives_the_validated_panel_carrier(tmp_path):
    """The deck fe/panel.py writes, read as a user deck, gives compute_carrier's carrier."""
    from impmob_uq.fe.attachments import interface_spring_lines
    from impmob_uq.fe.carrier import _nev_guess, compute_carrier, interface_nodes
    from impmob_uq.fe.panel import SandwichPanel, n_elements, panel_deck_lines

    panel = SandwichPanel.from_first_frequency(1.2, 0.9, 26.8, 116.6, 0.02, loss_factor=0.04,
                                               n_elements_x=12, n_elements_y=9)
    points = {"EPC-A.z": (0.5, 0.4), "MPU.z": (0.8, 0.6)}
    ref = compute_carrier(panel, points, 3000.0)
    nodes = interface_nodes(panel, points)
    deck = tmp_path / "panel.inp"
    deck.write_text("\n".join(panel_deck_lines(panel) + interface_spring_lines(nodes, n_elements(panel) + 1)) + "\n")
    iface = [InterfacePoint(label.split(".")[0], position_m=(*xy, 0.0), dofs=("z",)) for label, xy in points.items()]
    car, rep = build_deck_carrier(deck, iface, 3000.0, directions=("z",), nev=_nev_guess(panel, 3000.0),
                                  participation="frequency")
    c0 = ref.carrier
    assert car.dof_labels == c0.dof_labels and rep.nodes == {"EPC-A": nodes["EPC-A.z"], "MPU": nodes["MPU.z"]}
    assert car.damping_model == "hysteretic" and np.all(car.damping == 0.04)  # from *DAMPING, STRUCTURAL
    np.testing.assert_allclose(car.natural_frequency_hz, c0.natural_frequency_hz, rtol=1e-6)
    sign = np.sign(np.sum(car.mode_shapes * c0.mode_shapes, axis=1))
    np.testing.assert_allclose(car.mode_shapes * sign[:, None], c0.mode_shapes, rtol=1e-6, atol=1e-6 * np.abs(
        c0.mode_shapes).max())
    np.testing.assert_allclose(car.participation * sign[:, None], c0.participation, rtol=1e-6,
                               atol=1e-6 * np.abs(c0.participation).max())
    np.testing.assert_allclose(car.static_compliance, c0.static_compliance, rtol=1e-6)
    assert rep.mass_kg == pytest.approx(panel.mass_kg, rel=1e-6)  # EMAS of the S8R elements
    assert rep.kept_fraction["z"] == pytest.approx(np.sum(c0.participation[:, 0] ** 2) / panel.mass_kg, rel=1e-6)
    assert not [n for n in rep.notes if "SPRING1" in n]  # the deck has its connection springs already


@pytest.mark.calculix
@needs_ccx
def test_b31_participation_from_the_steady_state_step(tmp_path):
    """CalculiX's *FREQUENCY participation factors are wrong on B31 (C3D8I) beams (8.7x the mass);
    the bridge takes them from a modal steady-state step with unit gravity instead."""
    mesh = (DATA / "cantilever_mesh.inp").read_text().split("*ELEMENT")[0]
    mesh += "*ELEMENT, TYPE=B31, ELSET=EBEAM\n" + "".join(f"{e + 1}, {e + 1}, {e + 2}\n" for e in range(64))
    mesh += "*NSET, NSET=NROOT\n1\n"
    (tmp_path / "cantilever_mesh.inp").write_text(mesh)
    shutil.copy(BEAM, tmp_path / "cantilever.inp")
    car, rep = build_deck_carrier(tmp_path / "cantilever.inp", [InterfacePoint("TIP", node=65)], 500.0,
                                  directions=("z",), damping=0.01)
    lz = car.participation[:, 0]
    k = np.abs(lz) > 1e-3
    # Euler-Bernoulli effective-mass fractions 0.6131, 0.1883, 0.0647 within 0.5 % (measured
    # 0.61314, 0.18814, 0.06498) and frequencies within 0.5 %
    np.testing.assert_allclose(lz[k] ** 2 / MASS, MEFF_FRACTION[:3], rtol=5e-3)
    np.testing.assert_allclose(car.natural_frequency_hz[k], _cantilever_hz(EI_Z, 3), rtol=5e-3)
    assert any("steady-state" in n for n in rep.notes)
    with pytest.raises(InputError, match="rotational base directions"):
        build_deck_carrier(tmp_path / "cantilever.inp", [InterfacePoint("TIP", node=65)], 500.0,
                           directions=("z", "ry"), damping=0.01)


@pytest.mark.calculix
@pytest.mark.slow
@needs_ccx
def test_participation_factors_agree_with_the_static_gravity_solve(tmp_path):
    """Oracle K^-1 M r: the static response to unit gravity equals sum_n phi_n L_n / omega_n^2 over
    all modes. With the steady-state factors (default) the kept-mode sum converges to it as modes
    are added; CalculiX's *FREQUENCY table moves away (its higher-mode factors are off by up to
    20 % on this S8R panel, and its kept effective mass comes out 1-2 % of the mass low)."""
    from impmob_uq.fe.panel import SandwichPanel, panel_deck_lines

    panel = SandwichPanel.from_first_frequency(1.2, 0.9, 26.8, 116.6, 0.02, loss_factor=0.04,
                                               n_elements_x=12, n_elements_y=9)
    deck = tmp_path / "panel.inp"
    deck.write_text("\n".join(panel_deck_lines(panel)) + "\n")
    pt = [InterfacePoint("A", position_m=(0.5, 0.4, 0.0))]
    ratio = {}
    for route in ("auto", "frequency"):
        for fmax in (3000.0, 6000.0):
            car, rep = build_deck_carrier(deck, pt, fmax, directions=("z",), participation=route)
            ratio[route, fmax] = rep.gravity_modal_ratio["z"]
            if route == "auto" and fmax == 3000.0:
                kept_ssd = rep.kept_fraction["z"]
                # Kirchhoff plate: L_mn = 8 sqrt(M) / (pi^2 m n) for odd m, n, else 0: the first three
                # participating modes are (1,1), (3,1), (1,3); within 0.3 % (measured -0.2..+0.05 %;
                # the *FREQUENCY table gives -0.7 % and -0.9 % on (3,1) and (1,3))
                lz = np.abs(car.participation[:, 0])
                lz = lz[lz > 1e-3 * lz.max()][:3]
                np.testing.assert_allclose(lz, 8 * np.sqrt(26.8) / np.pi**2 * np.array([1, 1 / 3, 1 / 3]),
                                           rtol=3e-3)
            if route == "frequency" and fmax == 3000.0:
                kept_table = rep.kept_fraction["z"]
    # measured: auto 1.000089 (3 kHz) -> 1.000017 (6 kHz); table 0.99980 -> 0.99973
    assert abs(ratio["auto", 6000.0] - 1) < 5e-5
    assert abs(ratio["auto", 6000.0] - 1) < abs(ratio["auto", 3000.0] - 1) < 2e-4
    assert abs(ratio["frequency", 6000.0] - 1) > abs(ratio["frequency", 3000.0] - 1)
    assert kept_ssd - kept_table == pytest.approx(0.0105, abs=0.003)


@pytest.mark.calculix
@needs_ccx
def test_materials_with_different_structural_damping_fall_back_to_the_table(tmp_path):
    # a modal steady-state step sees non-proportional damping: the one-mode formula for L_n does
    # not hold, so the *FREQUENCY table is used (with a note); B32 beams: the table is right here
    text = BEAM.read_text().replace("cantilever_mesh.inp", str(DATA / "cantilever_mesh.inp"))
    text = text.replace("*DENSITY\n7800.", "*DENSITY\n7800.\n*DAMPING, STRUCTURAL=0.02")
    text += "*MATERIAL, NAME=OTHER\n*ELASTIC\n7e10, 0.3\n*DENSITY\n2700.\n"
    deck = tmp_path / "two_materials.inp"
    deck.write_text(text)
    car, rep = build_deck_carrier(deck, [InterfacePoint("TIP", node=65)], 500.0, directions=("z",), damping=0.01)
    assert any("*FREQUENCY table" in n for n in rep.notes)
    lz = car.participation[:, 0]
    np.testing.assert_allclose(lz[np.abs(lz) > 1e-3] ** 2 / MASS, MEFF_FRACTION[:3], rtol=0.015)
    with pytest.raises(InputError, match="different structural loss factors"):
        build_deck_carrier(deck, [InterfacePoint("TIP", node=65)], 500.0, directions=("z",), damping=0.01,
                           participation="steady_state")
