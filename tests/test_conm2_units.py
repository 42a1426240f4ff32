"""A Nastran deck's CONM2s as units (``[carrier] conm2 = "units"``, issue 14).

Oracles:

* the rigid unit of a CONM2 is the closed-form 6 x 6 rigid mass about its grid,
  ``[[m I, -m [c]x], [m [c]x, J_CG + m (|c|^2 I - c c^T)]]`` (c = CG - grid), written out here;
* the deck with its CONM2s solved by CalculiX as masses (``conm2 = "mass"``, ccx run directly
  here: ``*FREQUENCY`` and a static unit-gravity step) is the same structure as the deck without
  them plus the rigid units: the coupled natural frequencies and interface mode shapes of the
  rigid-unit model (the roots of det(I - w^2 H(w) M), H the carrier's modal receptance plus its
  static residual at the interface, M the units' rigid masses) match CalculiX's, and its
  quasi-static interface acceleration matches CalculiX's static deflection under unit gravity;
* a unit anchored on a CONM2 (``conm2 = <eid>``) is the same model as the unit placed by hand at
  the CONM2's grid with ``conm2 = "skip"`` (1e-12), on the small deck and on the shipped bus.
"""

from __future__ import annotations

import re
import shutil
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("pyNastran")

from impmob_uq.study.config import StudyError, load_study

needs_ccx = pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx not installed")
BUS = Path(__file__).resolve().parents[1] / "studies" / "bus_bdf"

NX, NY, DX = 12, 8, 0.05  # the plate: 0.6 x 0.4 m, 4 mm aluminium, CQUAD4 of 50 mm, edges clamped
RHO, T = 2700.0, 0.004
PLATE_MASS = 0.6 * 0.4 * T * RHO  # 2.592 kg
# CONM2 1002 on the RBE2 independent grid 2000 at (0.425, 0.175, 0): CG offset (0.01, 0.02, 0.05) m,
# inertia about the CG with products (Nastran I21 = 0.0002 -> J_xy = -0.0002; I32 = 0.0001 -> J_yz = -0.0001)
M2, GRID2 = 1.5, np.array([0.425, 0.175, 0.0])
CG2 = np.array([0.435, 0.195, 0.05])
J2 = np.array([[0.002, -0.0002, 0.0], [-0.0002, 0.003, -0.0001], [0.0, -0.0001, 0.0025]])


def _nid(i, j):
    return 1 + i + (NX + 1) * j


def _plate(path: Path, rbe3_mass: str | None = "point", extra: str = "") -> Path:
    """The plate deck (m-N-s): CONM2 1001 (0.5 kg) on shell grid 56, CONM2 1002 on an RBE2
    independent grid (offset and inertia), and on an RBE3 reference grid 3000 CONM2 1003 (0.8 kg,
    ``"point"``; ``"offset"``: its CG 40 mm off the plate; None: no mass there)."""
    lines = ["SOL 103", "CEND", "SPC = 1", "BEGIN BULK"]
    for j in range(NY + 1):
        for i in range(NX + 1):
            lines.append(f"GRID,{_nid(i, j)},,{i * DX:.4f},{j * DX:.4f},0.")
    e = 1
    for j in range(NY):
        for i in range(NX):
            lines.append(f"CQUAD4,{e},1,{_nid(i, j)},{_nid(i + 1, j)},{_nid(i + 1, j + 1)},{_nid(i, j + 1)}")
            e += 1
    lines += ["PSHELL,1,1,0.004,1,,1", f"MAT1,1,7.e10,,0.33,{RHO}"]
    edge = sorted({_nid(i, j) for i in range(NX + 1) for j in range(NY + 1) if i in (0, NX) or j in (0, NY)})
    lines += ["SPC1,1,123456," + ",".join(str(n) for n in edge[k:k + 6]) for k in range(0, len(edge), 6)]
    lines.append(f"CONM2,1001,{_nid(3, 4)},,0.5")
    lines.append("GRID,2000,,0.425,0.175,0.")
    lines.append(f"RBE2,2001,2000,123456,{_nid(8, 3)},{_nid(9, 3)},{_nid(9, 4)},{_nid(8, 4)}")
    lines += ["CONM2,1002,2000,-1,1.5,0.435,0.195,0.05", ",0.002,0.0002,0.003,0.,0.0001,0.0025"]
    lines.append("GRID,3000,,0.125,0.075,0.")
    lines += [f"RBE3,3001,,3000,123,1.,123,{_nid(2, 1)},{_nid(3, 1)}", f",{_nid(3, 2)},{_nid(2, 2)}"]
    if rbe3_mass == "point":
        lines.append("CONM2,1003,3000,,0.8")
    elif rbe3_mass == "offset":
        lines.append("CONM2,1003,3000,,0.8,0.,0.,0.04")
    lines += [extra, "ENDDATA"] if extra else ["ENDDATA"]
    path.mkdir(parents=True, exist_ok=True)
    deck = path / "plate.bdf"
    deck.write_text("\n".join(lines) + "\n")
    return deck


def _study(deck: Path, carrier: str = "", units: str = "", conm2: str = "units") -> str:
    return f"""
[study]
name = "plate_conm2"
[frequency]
min_hz = 10.0
max_hz = 300.0
points = 120
[carrier]
kind = "nastran_bdf"
deck = "{deck}"
units = "m-N-s"
conm2 = "{conm2}"
max_frequency_hz = 5000.0
directions = ["z"]
stiffness_damping_beta_s = 2e-5
cache_dir = "{deck.parent / 'cache'}"
{carrier}
{units}
[[parameters]]
name = "cs"
target = "carrier.stiffness"
mode = "factor"
distribution = {{ dist = "lognormal", median = 1.0, cov = 0.05 }}
[sampling]
seed = 1
[sampling.monte_carlo]
n = 8
[excitation]
direction = "z"
spec = [[10.0, 0.01], [300.0, 0.01]]
"""


def _rigid(m, cg, j, ref):
    """Closed-form 6 x 6 rigid mass about ref (module docstring)."""
    c = np.asarray(cg, float) - np.asarray(ref, float)
    cx = np.array([[0, -c[2], c[1]], [c[2], 0, -c[0]], [-c[1], c[0], 0]])
    out = np.zeros((6, 6))
    out[:3, :3] = m * np.eye(3)
    out[:3, 3:] = -m * cx
    out[3:, :3] = m * cx
    out[3:, 3:] = np.asarray(j, float) + m * (c @ c * np.eye(3) - np.outer(c, c))
    return out


@pytest.fixture(scope="module")
def plate_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("conm2_plate")


# --------------------------------------------------------------------------- rigid units
@needs_ccx
def test_every_conm2_becomes_a_rigid_unit_at_its_grid(plate_dir):
    """conm2 = "units" and no [[units]]: three rigid units (no modes). CONM2 1001 (named PM by
    [carrier.conm2_names]) on a shell grid: 0.5 I on x, y, z. CONM2 1002 on the RBE2 grid: the
    closed-form 6 x 6 about the grid (to 1e-12). CONM2 1003 on the RBE3 reference, CG 40 mm off:
    0.8 I on x, y, z, and a note that the offset's rotational coupling is not in the model. The
    carrier is the plate alone (2.592 kg)."""
    deck = _plate(plate_dir / "offset", rbe3_mass="offset")
    s = load_study(_study(deck, carrier='[carrier.conm2_names]\n1001 = "PM"'))
    units = {u.name: u for u in s.system.units}
    assert list(units) == ["PM", "CONM2_1002", "CONM2_1003"]
    assert s.system.carrier.mass_kg == pytest.approx(PLATE_MASS, rel=1e-9)
    assert units["PM"].interface_dofs == ("PM.x", "PM.y", "PM.z")
    np.testing.assert_allclose(units["PM"].rigid_mass, 0.5 * np.eye(3), rtol=0, atol=1e-15)
    u2 = units["CONM2_1002"]
    assert u2.interface_dofs == tuple(f"CONM2_1002.{d}" for d in ("x", "y", "z", "rx", "ry", "rz"))
    np.testing.assert_allclose(u2.rigid_mass, _rigid(M2, CG2, J2, GRID2), rtol=0, atol=1e-12)
    assert u2.n_modes == 0 and u2.total_mass_kg == pytest.approx(M2)
    np.testing.assert_allclose(units["CONM2_1003"].rigid_mass, 0.8 * np.eye(3), rtol=0, atol=1e-15)
    assert any("CONM2_1003" in n and "not in the model" in n for n in s.notes)
    rows = [p for p in s.provenance if p.input.startswith("unit ")]
    assert [p.input for p in rows] == ["unit PM", "unit CONM2_1002", "unit CONM2_1003"]
    assert {p.kind for p in rows} == {"fe_model"}
    meta = s.carrier.metadata["conm2_units"]
    assert [r["unit"] for r in meta["rigid"]] == ["PM", "CONM2_1002", "CONM2_1003"]


def _ccx_mass_model(deck: Path, out: Path):
    """CalculiX on the deck with its CONM2s as masses: frequencies [Hz], shapes (mode -> node ->
    (3,)) and the static deflection under unit gravity along +z (node -> (3,)), and the RBE2's
    rotation node (its translations are the rigid body's rotations)."""
    from impmob_uq.fe.calculix import parse_dat, run_ccx
    from impmob_uq.fe.nastran_bdf import convert_bdf
    from impmob_uq.fe.user_deck import read_deck

    conv = convert_bdf(deck, out, units="m-N-s", conm2="mass")
    dm = read_deck(conv.inp_path)
    rot = dm.rigid_body_of_ref(2000)["rot"]
    body = [e for e, (t, _) in sorted(dm.element_nodes.items()) if not t.startswith("SPRING")]
    sets = ["*ELSET, ELSET=EBODYT"] + [", ".join(map(str, body[k:k + 10])) for k in range(0, len(body), 10)]
    sets += ["*NSET, NSET=NOUT", f"{_nid(3, 4)}, 2000, {rot}"]
    steps = ["*STEP", "*FREQUENCY", "20", "*NODE PRINT, NSET=NOUT", "U", "*END STEP",
             "*STEP", "*STATIC", "*DLOAD", "EBODYT, GRAV, 1., 0., 0., 1.", "*NODE PRINT, NSET=NOUT", "U", "*END STEP"]
    d = parse_dat(run_ccx(conv.inp_path.read_text() + "\n".join(sets + steps) + "\n", timeout_s=300).dat)
    return np.asarray(d.frequency_hz[0]), d.mode_displacements[0], d.static_displacements[0], rot


@needs_ccx
@pytest.mark.slow
def test_rigid_units_give_the_deck_with_its_masses(plate_dir):
    """The plate with CONM2 1001 (shell grid) and 1002 (RBE2, offset and inertia), conm2 = "units"
    against CalculiX with conm2 = "mass" (carrier modes to 5 kHz, static residual):

    * coupled natural frequencies below 1.2 kHz (the ten of CalculiX: 102.7 .. 1180 Hz) within
      2e-4, those below 300 Hz within 5e-5 (measured 3e-7 .. 1.1e-5 below 300 Hz, up to 1.2e-4 at
      1.18 kHz: the static residual makes the truncated modes' error grow as (f / 5 kHz)^2);
    * the coupled interface shapes (x, y, z of both grids, rx, ry, rz of the RBE2 grid, where the
      offset's rotational coupling acts) with MAC >= 0.9999 against CalculiX's (measured >= 0.999999);
    * the quasi-static interface acceleration (h_z - 1) / w^2 at 0.5 Hz, i.e. the deflection under
      unit gravity, equal to CalculiX's static one to 1e-3 on z, rx, ry (measured 6e-6 .. 1.8e-4;
      the dynamic term is (0.5 / 102.7)^2 = 2e-5, the rest the residual's truncation).
    """
    from scipy.optimize import brentq

    from impmob_uq.solver import solve

    deck = _plate(plate_dir / "two", rbe3_mass=None)
    s = load_study(_study(deck))
    car = s.system.carrier
    names = [u.name for u in s.system.units]
    assert names == ["CONM2_1001", "CONM2_1002"]
    f_fe, shapes, static, rot = _ccx_mass_model(deck, plate_dir / "two" / "mass")
    # the rigid-unit model's coupled modes: det(I - w^2 H(w) M) = 0, poles of H removed
    phi, wn = np.asarray(car.mode_shapes), 2 * np.pi * np.asarray(car.natural_frequency_hz)
    g_res = np.asarray(car.residual_compliance())
    p = phi.shape[1]
    mass = np.zeros((p, p))
    for u in s.system.units:
        idx = [car.dof_labels.index(d) for d in u.interface_dofs]
        mass[np.ix_(idx, idx)] += u.rigid_mass

    def dyn(w):
        return np.eye(p) - w**2 * ((phi.T / (wn**2 - w**2)) @ phi + g_res) @ mass

    def det(w):
        return np.linalg.det(dyn(w)) * np.prod(1 - w**2 / wn**2)

    w = 2 * np.pi * np.linspace(1.0, 1200.0, 24000)
    v = np.array([det(x) for x in w])
    roots = np.array([brentq(det, w[i], w[i + 1]) for i in range(len(w) - 1) if v[i] * v[i + 1] < 0]) / (2 * np.pi)
    ref = f_fe[f_fe < 1200.0]
    assert len(roots) == len(ref) == 10
    rel = roots / ref - 1
    assert np.max(np.abs(rel)) < 2e-4, rel
    assert np.max(np.abs(rel[ref < 300])) < 5e-5, rel
    # interface shapes: null vector of the dynamic matrix -> interface displacement H M x = x / w^2
    labels = list(car.dof_labels)
    nodes = {"CONM2_1001": _nid(3, 4), "CONM2_1002": 2000}
    for k, fk in enumerate(roots):
        _, _, vh = np.linalg.svd(dyn(2 * np.pi * fk))
        x = vh[-1]
        fe = []
        for lab in labels:
            pt, d = lab.rsplit(".", 1)
            node, comp = (rot, "xyz".index(d[1])) if d.startswith("r") else (nodes[pt], "xyz".index(d))
            fe.append(shapes[k + 1][node][comp])
        fe = np.array(fe)
        mac = (x @ fe) ** 2 / ((x @ x) * (fe @ fe))
        assert mac >= 0.9999, (k, fk, mac)
    # quasi-static: (h - 1) / w^2 is the deflection under unit gravity
    f0 = 0.5
    r = solve(s.system, np.array([f0, 2 * f0]), keep_transfer=True)
    h = r.h_accel[0, :, 0]
    defl = (h.real - np.array([1.0 if lab.endswith(".z") else 0.0 for lab in labels])) / (2 * np.pi * f0) ** 2
    for i, lab in enumerate(labels):
        pt, d = lab.rsplit(".", 1)
        node, comp = (rot, "xyz".index(d[1])) if d.startswith("r") else (nodes[pt], "xyz".index(d))
        if d in ("z", "rx", "ry"):
            assert defl[i] == pytest.approx(static[node][comp], rel=1e-3), lab


# --------------------------------------------------------------------------- anchors
_BOX = """
[[units]]
name = "BOX"
kind = "effective_mass_table"
dofs = ["x", "y", "z", "rx", "ry", "rz"]
mass_kg = 1.5
cg_m = [0.435, 0.195, 0.05]
inertia_kg_m2 = [[0.002, -0.0002, 0.0], [-0.0002, 0.003, -0.0001], [0.0, -0.0001, 0.0025]]
{ref}
damping = 0.02
modes = [
  {{ frequency_hz = 140.0, participation = [0.0, 0.0, 0.9, 0.02, -0.01, 0.0] }},
  {{ frequency_hz = 260.0, participation = [0.7, 0.0, 0.0, 0.0, 0.03, 0.0] }},
]
{anchor}
[[units]]
name = "PM"
dof = "PM.z"
modes = [[180.0, 0.3]]
total_mass_kg = {pm_mass}
damping = 0.03
{pm_anchor}
"""


@needs_ccx
def test_anchored_units_equal_the_units_placed_by_hand(plate_dir):
    """[[units]] conm2 = 1002 (an effective-mass table, six DOFs, reference_m left out: the grid)
    and conm2 = 1001 (a one-DOF "modes" unit) with conm2 = "units" give the same coupled response
    (1e-12) as conm2 = "skip" with [[carrier.interface]] BOX at grid 2000 and PM at grid 56 and
    reference_m = the grid, the study as written before anchors existed. The anchored units' masses
    equal their CONM2s' (no note); the deck's CONM2 1003 becomes a rigid unit in the first and is
    left out in the second, so it is removed here."""
    from impmob_uq.solver import solve

    deck = _plate(plate_dir / "anchor", rbe3_mass=None)
    by_hand = load_study(_study(
        deck, conm2="skip",
        carrier=f'[[carrier.interface]]\nname = "BOX"\nnode = 2000\ndofs = ["x", "y", "z", "rx", "ry", "rz"]\n'
                f'[[carrier.interface]]\nname = "PM"\nnode = {_nid(3, 4)}\ndofs = ["z"]',
        units=_BOX.format(ref="reference_m = [0.425, 0.175, 0.0]", anchor="", pm_mass=0.5, pm_anchor="")))
    anchored = load_study(_study(deck, units=_BOX.format(ref="", anchor="conm2 = 1002", pm_mass=0.5,
                                                         pm_anchor="conm2 = 1001")))
    assert [u.name for u in anchored.system.units] == ["BOX", "PM"]
    assert not [n for n in anchored.notes if "CONM2" in n]
    f = anchored.f_hz
    a, b = solve(by_hand.system, f), solve(anchored.system, f)
    assert list(a.channels.names) == list(b.channels.names)
    np.testing.assert_allclose(b.psd, a.psd, rtol=1e-12, atol=0)
    assert anchored.carrier.metadata["conm2_units"]["anchors"]["BOX"] == {"eid": 1002, "grid": 2000, "mass_kg": 1.5}


@needs_ccx
def test_anchored_unit_mass_against_its_conm2(plate_dir):
    """A unit 10 % heavier than its CONM2 is a note naming both masses; 30 % heavier is an error
    (beyond 20 %: the wrong CONM2 or the deck's units)."""
    deck = _plate(plate_dir / "anchor", rbe3_mass=None)
    s = load_study(_study(deck, units=_BOX.format(ref="", anchor="conm2 = 1002", pm_mass=0.55,
                                                  pm_anchor="conm2 = 1001")))
    assert any(n.startswith("units.PM: mass 0.55 kg against 0.5 kg of CONM2 1001 (+10.00 %)") for n in s.notes)
    with pytest.raises(StudyError, match=r"units\[1\]\.conm2: mass 0.65 kg against 0.5 kg of CONM2 1001 \(\+30.00 %\)"):
        load_study(_study(deck, units=_BOX.format(ref="", anchor="conm2 = 1002", pm_mass=0.65,
                                                  pm_anchor="conm2 = 1001")))
    with pytest.raises(StudyError, match=r"units\[0\]\.reference_m: \[0.4, 0.175, 0.0\] m is 0.025 m from the grid"):
        load_study(_study(deck, units=_BOX.format(ref="reference_m = [0.4, 0.175, 0.0]", anchor="conm2 = 1002",
                                                  pm_mass=0.5, pm_anchor="conm2 = 1001")))


# --------------------------------------------------------------------------- bad input
def _problems(text: str) -> list[str]:
    with pytest.raises(StudyError) as exc:
        load_study(text)
    return exc.value.problems


def test_bad_anchors_and_names_are_one_clear_problem_each(plate_dir):
    """Found before any FE run (pyNastran reads the deck, no ccx): an anchor that is no CONM2 of
    the deck, two units on one CONM2, a rotational unit DOF on a shell grid, a name table entry
    that is no CONM2, a rigid unit named like a unit, an interface point on a CONM2 grid."""
    deck = _plate(plate_dir / "bad")
    units = _BOX.format(ref="", anchor="conm2 = 1009", pm_mass=0.5, pm_anchor="conm2 = 1001")
    msgs = _problems(_study(deck, units=units))
    assert any(re.match(r"units\[0\]\.conm2: 1009 is not a CONM2 of the deck 'plate.bdf'; its CONM2s are "
                        r"\[1001, 1002, 1003\]", m) for m in msgs), msgs
    units = _BOX.format(ref="", anchor="conm2 = 1001", pm_mass=0.5, pm_anchor="conm2 = 1001")
    msgs = _problems(_study(deck, units=units))
    assert "units[1].conm2: CONM2 1001 is already the anchor of unit 'BOX'; expected one unit per CONM2" in msgs
    units = _BOX.format(ref="", anchor="conm2 = 1001", pm_mass=0.5, pm_anchor="conm2 = 1003")
    msgs = _problems(_study(deck, units=units))
    assert any(m.startswith("units[0].conm2: CONM2 1001: the unit's DOFs ['rx', 'ry', 'rz'] need rotations at GRID 56")
               for m in msgs), msgs
    units = _BOX.format(ref="", anchor="conm2 = 1002", pm_mass=0.5, pm_anchor="")
    msgs = _problems(_study(deck, units=units, carrier='[carrier.conm2_names]\n1001 = "PM"\n7 = "X"'))
    assert "carrier.conm2_names.7: 7 is not a CONM2 of the deck; its CONM2s are [1001, 1002, 1003]" in msgs
    assert any(m.startswith("carrier.conm2_names.1001: the rigid unit of CONM2 1001 is named 'PM', like a [[units]]")
               for m in msgs), msgs
    msgs = _problems(_study(deck, carrier=f'[[carrier.interface]]\nname = "P"\nnode = {_nid(3, 4)}\ndofs = ["z"]'))
    assert any(m.startswith("carrier.interface[0].node: 56 is the grid of a CONM2") for m in msgs), msgs


def test_an_anchor_needs_conm2_units(plate_dir):
    """conm2 = <eid> with conm2 = "mass" (the CONM2 is a carrier mass: it would count twice), and on
    another carrier kind: one problem per unit."""
    deck = _plate(plate_dir / "bad")
    units = _BOX.format(ref="", anchor="conm2 = 1002", pm_mass=0.5, pm_anchor="")
    msgs = _problems(_study(deck, units=units, conm2="mass",
                            carrier='[[carrier.interface]]\nname = "BOX"\nnode = 2000\n'
                                    'dofs = ["x", "y", "z", "rx", "ry", "rz"]'))
    assert ("units[0].conm2: 1002: a CONM2 anchor needs [carrier] kind = 'nastran_bdf' with conm2 = 'units'; "
            "carrier.conm2 is 'mass'") in msgs
    plate = """
[study]
name = "p"
[frequency]
min_hz = 10.0
max_hz = 300.0
points = 50
[carrier]
kind = "plate"
length_x_m = 0.6
length_y_m = 0.4
mass_kg = 2.6
first_frequency_hz = 80.0
[[units]]
name = "PM"
position_m = [0.15, 0.2]
modes = [[180.0, 0.3]]
damping = 0.03
conm2 = 1001
[[parameters]]
name = "cs"
target = "carrier.stiffness"
mode = "factor"
distribution = { dist = "lognormal", median = 1.0, cov = 0.05 }
[sampling]
seed = 1
[sampling.monte_carlo]
n = 8
[excitation]
direction = "z"
spec = [[10.0, 0.01], [300.0, 0.01]]
"""
    msgs = _problems(plate)
    assert ("units[0].conm2: 1001: a CONM2 anchor needs [carrier] kind = 'nastran_bdf' with conm2 = 'units'; the "
            "carrier is of kind 'plate'") in msgs


# --------------------------------------------------------------------------- the bus
def _bus_with_anchors() -> str:
    """bus_bdf.toml with conm2 = "units", no [[carrier.interface]] and each unit on its CONM2."""
    text = (BUS / "bus_bdf.toml").read_text()
    text = text.replace('conm2 = "skip"                 # the boxes are the units below: not twice',
                        'conm2 = "units"')
    text = re.sub(r"\[\[carrier\.interface\]\]\nname = \"\w+\"\nnode = \d+ +# its mounting GRID\n"
                  r"dofs = \[\"x\", \"y\", \"z\"\]\n\n", "", text)
    text = re.sub(r"(mass_kg = \d+ +# CONM2 (\d+)\n)", r"\1conm2 = \2\n", text)
    assert "[[carrier.interface]]" not in text and text.count("conm2 = 60") == 8
    return text


@needs_ccx
@pytest.mark.slow
@pytest.mark.calculix
def test_bus_with_anchors_is_the_shipped_bus():
    """The shipped bus study written with anchors ([carrier] conm2 = "units", each [[units]] with
    conm2 = its CONM2, no [[carrier.interface]]) is the same system as bus_bdf.toml as shipped:
    the carrier (same converted deck, points and DOFs: the same cached carrier) and the coupled
    response of every channel to 1e-12, under each axis; every anchored box's mass is its CONM2's."""
    from impmob_uq.solver import solve

    shipped = load_study(BUS / "bus_bdf.toml")
    anchored = load_study(_bus_with_anchors(), base_dir=BUS)
    assert not [n for n in anchored.notes if "CONM2" in n]
    assert anchored.system.carrier.dof_labels == shipped.system.carrier.dof_labels
    f = shipped.f_hz
    for case in ("x", "y", "z"):
        a = solve(shipped.for_load_case(case).system, f)
        b = solve(anchored.for_load_case(case).system, f)
        assert list(a.channels.names) == list(b.channels.names)
        np.testing.assert_allclose(b.psd, a.psd, rtol=1e-12, atol=0)


# --------------------------------------------------------------------------- levels and report
@needs_ccx
@pytest.mark.slow
def test_rigid_units_have_levels_and_the_report_shows_them(plate_dir, tmp_path):
    """A small run (8 LHS samples) of the plate with one anchored modal unit (PM on CONM2 1001)
    and two rigid units: every unit has levels (acceleration specs); force limits are derived for
    the modal unit and skipped for the rigid ones with the reason; the report lists them all."""
    import pandas as pd

    from impmob_uq.io.results import write_results
    from impmob_uq.study.run import run_study

    pm = """
[[units]]
name = "PM"
dof = "PM.z"
modes = [[180.0, 0.3]]
total_mass_kg = 0.5
damping = 0.03
conm2 = 1001
[outputs]
channels = ["accel", "force"]
[levels]
force_limits = true
"""
    deck = _plate(plate_dir / "levels")
    s = load_study(_study(deck, units=pm))
    assert [u.name for u in s.system.units] == ["PM", "CONM2_1002", "CONM2_1003"]
    res = run_study(s, n_jobs=1, quiet=True)
    folder = write_results(res, tmp_path / "out", quiet=True)
    summary = pd.read_csv(folder / "summary.csv").set_index("unit")
    assert list(summary.index) == ["PM", "CONM2_1002", "CONM2_1003"]
    assert np.all(summary["qualification_grms"] > 0)
    fl = pd.read_csv(folder / "levels" / "force_limits.csv").set_index("unit")
    assert np.isfinite(fl.loc["PM", "force_limit_rms_n"])
    for u in ("CONM2_1002", "CONM2_1003"):
        assert fl.loc[u, "error"] == ("force limits not derived: the two-DOF method needs a unit with modes on one "
                                      "interface point (this unit is rigid, without modes)")
    report = (folder / "report.md").read_text()
    for u in ("PM", "CONM2_1002", "CONM2_1003"):
        assert f"### {u}" in report


@needs_ccx
def test_a_unit_on_feet_replaces_its_conm2(plate_dir):
    """A unit on three feet (the [[carrier.interface]] grids 36, 39 and 75) naming CONM2 1002: the
    CONM2 is neither a rigid unit nor a point (its grid 2000 is not in the carrier), the unit's
    mass is checked against it (equal: no note), a note says the CONM2 is replaced; the two other
    CONM2s are rigid units."""
    feet = "\n".join(f'[[carrier.interface]]\nname = "BOX.{n}"\nnode = {g}\ndofs = ["x", "y", "z"]'
                     for n, g in (("f1", _nid(7, 2)), ("f2", _nid(10, 2)), ("f3", _nid(10, 5))))
    unit = _BOX.split("[[units]]\nname = \"PM\"")[0].format(ref="reference_m = [0.425, 0.175, 0.0]",
                                                          anchor="conm2 = 1002")
    unit += "".join(f'[[units.feet]]\nname = "{n}"\nposition_m = [{x}, {y}, 0.0]\n'
                    for n, x, y in (("f1", 0.35, 0.1), ("f2", 0.5, 0.1), ("f3", 0.5, 0.25)))
    s = load_study(_study(_plate(plate_dir / "feet"), carrier=feet, units=unit))
    assert [u.name for u in s.system.units] == ["BOX", "CONM2_1001", "CONM2_1003"]
    assert not any(d.startswith("CONM2_1002") for d in s.system.carrier.dof_labels)
    assert s.system.units[0].interface_dofs[:3] == ("BOX.f1.x", "BOX.f1.y", "BOX.f1.z")
    assert any(n.startswith("units.BOX: a unit on several points; CONM2 1002 (GRID 2000) is left out") for n in s.notes)
    assert not any(n.startswith("units.BOX: mass") for n in s.notes)
