"""Participation factors of a CalculiX deck carrier with *MASS elements on constrained nodes
(impmob_uq.fe.user_deck, issue 14 defect).

The defect: with a CONM2 on an RBE2 (the converter's six masses on dependent nodes of a
``*RIGID BODY``) or on an RBE3 reference (a dependent DOF of an ``*EQUATION``), the modal
steady-state step that gives the participation factors put its ``*CLOAD`` on dependent DOFs,
which CalculiX 2.20 takes wrong on shell decks: the kept modes gave 1.125 x the static gravity
response, and a mass on an RBE3 reference made the build refuse (effective masses 102.5 % of the
rigid-body mass). The loads now go to the independent DOFs they depend on (the equation's other
terms; the rigid body's reference node with the moment on its rotation node).

Oracles, none from the builder's own arithmetic:

* CalculiX's static solve under unit gravity (a separate ccx run of the deck with its masses):
  the modal sum ``sum_n phi_n L_n / omega_n^2`` at every interface DOF equals it up to the
  truncation of the modes above the top frequency;
* the free mass of the clamped plate, counted by hand: the masses plus the plate less the
  gravity load of its 40 clamped edge nodes (bilinear elements: a quarter of each element's mass
  on each corner node, (4 corners x 1 + 36 edge nodes x 2 elements) / 4 = 19 element masses
  of 2.592 / 96 kg = 0.513 kg); the effective masses of the kept modes stay below it and the truncated modes
  carry the rest;
* CalculiX's own ``*FREQUENCY`` of the same deck for the natural frequencies;
* the load transfer itself against the rigid-body and equation closed forms (force and moment
  balance).
"""

from __future__ import annotations

import shutil
import sys
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.errors import InputError
from impmob_uq.fe.user_deck import InterfacePoint, _mass_loads, build_deck_carrier, read_deck

needs_ccx = pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx not installed")
BEAM_DIR = Path(__file__).parent / "data" / "fe_deck"


def _conm2_helpers():
    """The plate deck helpers of tests/test_conm2_units.py (pyNastran needed)."""
    pytest.importorskip("pyNastran")
    sys.path.insert(0, str(Path(__file__).parent))
    import test_conm2_units as t

    return t


# --------------------------------------------------------------------------- small decks
NX, NY, NZ, LX, LY, LZ = 12, 2, 2, 0.3, 0.04, 0.04  # aluminium bar of C3D8, clamped at x = 0


def _bid(i, j, k):
    return 1 + i + (NX + 1) * (j + (NY + 1) * k)


#: the bar's masses: 0.3 kg on node 1003 of the tip *RIGID BODY (reference 1001, rotation node
#: 1002), 0.2 kg on node 1004 whose translations an *EQUATION ties to the mean of four top nodes
BAR_REF, BAR_ROT, BAR_PM, BAR_EQ = 1001, 1002, 1003, 1004
BAR_TOP = [_bid(i, j, NZ) for i in (6, 7) for j in (0, 1)]


def _bar_deck(path: Path) -> Path:
    lines = ["*NODE, NSET=NALL"]
    for k in range(NZ + 1):
        for j in range(NY + 1):
            for i in range(NX + 1):
                lines.append(f"{_bid(i, j, k)}, {i * LX / NX:.6g}, {j * LY / NY:.6g}, {k * LZ / NZ:.6g}")
    lines += [f"{BAR_REF}, {LX}, 0.02, 0.02", f"{BAR_ROT}, {LX}, 0.02, 0.02", f"{BAR_PM}, {LX + 0.03}, 0.01, 0.05",
              f"{BAR_EQ}, 0.15, 0.02, 0.06", "*ELEMENT, TYPE=C3D8, ELSET=EBAR"]
    e = 1
    for k in range(NZ):
        for j in range(NY):
            for i in range(NX):
                n = [_bid(i, j, k), _bid(i + 1, j, k), _bid(i + 1, j + 1, k), _bid(i, j + 1, k), _bid(i, j, k + 1),
                     _bid(i + 1, j, k + 1), _bid(i + 1, j + 1, k + 1), _bid(i, j + 1, k + 1)]
                lines.append(f"{e}, " + ", ".join(map(str, n)))
                e += 1
    lines += ["*MATERIAL, NAME=AL", "*ELASTIC", "7e10, 0.33", "*DENSITY", "2700.",
              "*SOLID SECTION, ELSET=EBAR, MATERIAL=AL",
              "*ELEMENT, TYPE=MASS, ELSET=EMP", f"2001, {BAR_PM}", "*MASS, ELSET=EMP", "0.3",
              "*ELEMENT, TYPE=MASS, ELSET=EME", f"2002, {BAR_EQ}", "*MASS, ELSET=EME", "0.2"]
    face = [_bid(NX, j, k) for k in range(NZ + 1) for j in range(NY + 1)]
    lines += ["*NSET, NSET=NTIP", ", ".join(map(str, face + [BAR_PM])),
              f"*RIGID BODY, NSET=NTIP, REF NODE={BAR_REF}, ROT NODE={BAR_ROT}", "*EQUATION"]
    for d in (1, 2, 3):  # one equation over two lines (continuation), three under one keyword
        lines += ["5", f"{BAR_EQ}, {d}, 1., " + ", ".join(f"{n}, {d}, -0.25" for n in BAR_TOP[:3]),
                  f"{BAR_TOP[3]}, {d}, -0.25"]
    lines += ["*BOUNDARY"] + [f"{_bid(0, j, k)}, 1, 3" for k in range(NZ + 1) for j in range(NY + 1)]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def _beam_deck(path: Path) -> Path:
    """The B32 cantilever of tests/data/fe_deck with 0.4 kg on node 1003 of a tip rigid body
    (reference 1001, rotation node 1002) and 0.2 kg on node 1004 tied to the mid node 33."""
    lines = [f"*INCLUDE, INPUT={BEAM_DIR / 'cantilever.inp'}", "*NODE", "1001, 1., 0., 0.", "1002, 1., 0., 0.",
             "1003, 1.02, 0.01, 0.05", "1004, 0.5, 0.0, 0.03",
             "*ELEMENT, TYPE=MASS, ELSET=EM1", "2001, 1003", "*MASS, ELSET=EM1", "0.4",
             "*ELEMENT, TYPE=MASS, ELSET=EM2", "2002, 1004", "*MASS, ELSET=EM2", "0.2",
             "*NSET, NSET=NTIPB", "63, 64, 65, 1003", "*RIGID BODY, NSET=NTIPB, REF NODE=1001, ROT NODE=1002",
             "*EQUATION"] + [ln for d in (1, 2, 3) for ln in ("2", f"1004, {d}, 1., 33, {d}, -1.")]
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(lines) + "\n")
    return path


def _static_gravity(deck: Path, body_sets: str, nodes: list[int]) -> list[dict]:
    """CalculiX's static deflection under unit gravity along x, y, z: ``[{node: (ux, uy, uz)}]``."""
    from impmob_uq.fe.calculix import parse_dat, run_ccx

    steps = []
    for g in np.eye(3):
        steps += ["*STEP", "*STATIC", "*DLOAD, OP=NEW", f"EALLG, GRAV, 1., {g[0]:g}, {g[1]:g}, {g[2]:g}",
                  "*NODE PRINT, NSET=NOUTG", "U", "*END STEP"]
    text = read_deck(deck).text + "\n".join(["*ELSET, ELSET=EALLG", body_sets, "*NSET, NSET=NOUTG",
                                         ", ".join(map(str, nodes))] + steps) + "\n"
    run = run_ccx(text, timeout_s=300, keep_dir=deck.parent / "static")
    return parse_dat(run.dat).static_displacements


def _modal_sum(car, k: int) -> np.ndarray:
    phi = np.asarray(car.mode_shapes)
    w2 = (2 * np.pi * np.asarray(car.natural_frequency_hz)) ** 2
    return phi.T @ (np.asarray(car.participation)[:, k] / w2)


# --------------------------------------------------------------------------- no solver
def test_read_deck_reads_equations_with_continuation_lines(tmp_path):
    m = read_deck(_bar_deck(tmp_path / "bar.inp"))
    assert len(m.equations) == 3
    assert m.equations[2] == [(BAR_EQ, 3, 1.0)] + [(n, 3, -0.25) for n in BAR_TOP]
    deck = tmp_path / "bad.inp"
    deck.write_text(_bar_deck(tmp_path / "b2.inp").read_text().replace(f"{BAR_TOP[3]}, 3, -0.25\n", ""))
    with pytest.raises(InputError, match="\\*EQUATION with 5 terms ends after 4; expected 5"):
        read_deck(deck)
    deck.write_text(_bar_deck(tmp_path / "b3.inp").read_text() + "*EQUATION\n3\n1, 1, 1., 2, 1, -1.\n")
    with pytest.raises(InputError, match="the last \\*EQUATION has 2 of its 3 terms"):
        read_deck(deck)


def test_mass_loads_go_to_independent_dofs_with_force_and_moment_balance(tmp_path):
    """Unit gravity along z on the bar's masses: the equation node's 0.2 kg puts 0.25 x 0.2 =
    0.05 N on z of each of its four nodes; the 0.3 kg on the rigid body's node at
    x - x_ref = (0.03, -0.01, 0.03) m puts 0.3 N on z of the reference node and the moment
    (x - x_ref) x (0, 0, 0.3 N) = (-0.003, -0.009, 0) N m on the rotation node's DOFs 1, 2."""
    m = read_deck(_bar_deck(tmp_path / "bar.inp"))
    got = {(n, d): v for n, d, v in _mass_loads(m, 2)}
    want = {**{(n, 3): 0.05 for n in BAR_TOP}, (BAR_REF, 3): 0.3, (BAR_ROT, 1): -0.003, (BAR_ROT, 2): -0.009}
    assert set(got) == set(want)
    for k, v in want.items():
        assert got[k] == pytest.approx(v, rel=1e-12, abs=1e-15), k
    # along x: the moment (x - x_ref) x (0.3, 0, 0) = (0, 0.009, 0.003) N m
    got = {(n, d): v for n, d, v in _mass_loads(m, 0)}
    assert got[(BAR_REF, 1)] == pytest.approx(0.3) and (BAR_ROT, 1) not in got
    assert got[(BAR_ROT, 2)] == pytest.approx(0.009) and got[(BAR_ROT, 3)] == pytest.approx(0.003)


def test_mass_loads_refuse_a_transformed_node_and_a_body_without_reference(tmp_path):
    text = _bar_deck(tmp_path / "bar.inp").read_text()
    deck = tmp_path / "t.inp"
    deck.write_text(text + f"*NSET, NSET=NT\n{BAR_TOP[0]}\n*TRANSFORM, NSET=NT\n1., 0., 0., 0., 1., 0.\n")
    with pytest.raises(InputError, match=f"node {BAR_TOP[0]} .*\\*TRANSFORM"):
        _mass_loads(read_deck(deck), 2)
    deck.write_text(text.replace(f", REF NODE={BAR_REF}, ROT NODE={BAR_ROT}", ""))
    with pytest.raises(InputError, match="without REF NODE and ROT NODE"):
        _mass_loads(read_deck(deck), 2)


def test_cache_key_holds_the_participation_route(monkeypatch, tmp_path):
    """A carrier cached before the route changed is not reused: the key parts name the route and
    the builder version, and another route gives another key."""
    import impmob_uq.fe.user_deck as ud
    from impmob_uq.io.carrier_cache import cache_key, deck_key_parts

    deck = _bar_deck(tmp_path / "bar.inp")
    kw = dict(directions=["z"], base_reference_m=[0, 0, 0], damping=0.01, damping_model="viscous",
              ccx_version="2.20")
    pts = [InterfacePoint("TIP", node=BAR_REF)]
    parts = deck_key_parts(deck, pts, 1000.0, **kw)
    assert parts["participation_route"] == ud.PARTICIPATION_ROUTE
    assert parts["builder"].endswith(f"/{ud.BUILDER_VERSION}") and ud.BUILDER_VERSION >= 3
    monkeypatch.setattr(ud, "PARTICIPATION_ROUTE", "another route")
    assert cache_key(deck_key_parts(deck, pts, 1000.0, **kw)) != cache_key(parts)


# --------------------------------------------------------------------------- the plate of the report
#: the plate's free mass: plate and masses less the gravity load of the clamped edge nodes
#: (module docstring: 19 element masses of 2.592 / 96 kg = 0.513 kg)
EDGE_LOAD_KG = 19 * 2.592 / 96


@pytest.mark.calculix
@needs_ccx
@pytest.mark.parametrize("rbe3_mass, total_kg", [(None, 2.592 + 0.5 + 1.5), ("point", 2.592 + 0.5 + 1.5 + 0.8)])
def test_plate_with_masses_on_rbe2_and_rbe3_against_the_static_solve(tmp_path, rbe3_mass, total_kg):
    """The clamped 0.6 x 0.4 m S4 plate of tests/test_conm2_units.py converted with conm2 =
    "mass" (0.5 kg on a shell grid, 1.5 kg with offset and inertia on an RBE2: six masses on the
    rigid body's nodes; with "point" also 0.8 kg on the RBE3 reference), carrier modes to 5 kHz
    (35 / 36 modes), interface at the shell grid (z) and the RBE2 grid (x .. rz), base along z:

    * the modal sum at PM.z, RB.z, RB.rx, RB.ry equals CalculiX's static deflection under unit
      gravity to 2e-4 (measured 2e-6 .. 4.1e-5: the modes above 5 kHz; before the fix 0.90 ..
      1.05 at these DOFs, 1.125 reported, and with the RBE3 mass the build refused at 102.5 %);
      the builder's own gravity ratio is 1 to 1e-4 (measured 1.000013);
    * the kept effective mass lies between 95 % and 100 % of the free mass (total less the
      0.513 kg on the clamped edges; measured 96.4 % and 97.0 %; before the fix 112 %);
    * the natural frequencies are CalculiX's *FREQUENCY of the deck (the first 20, 1e-6).
    """
    t = _conm2_helpers()
    from impmob_uq.fe.nastran_bdf import convert_bdf

    deck = t._plate(tmp_path / "plate", rbe3_mass=rbe3_mass)
    f_fe, _, static, rot = t._ccx_mass_model(deck, tmp_path / "ref")
    inp = convert_bdf(deck, tmp_path / "conv", units="m-N-s", conm2="mass").inp_path
    pts = [InterfacePoint("PM", node=t._nid(3, 4), dofs=("z",)),
           InterfacePoint("RB", node=2000, dofs=("x", "y", "z", "rx", "ry", "rz"))]
    car, rep = build_deck_carrier(inp, pts, 5000.0, directions=("z",), damping=0.01)
    assert rep.mass_kg == pytest.approx(total_kg, rel=1e-9)
    modal = _modal_sum(car, 0)
    where = {"PM.z": (t._nid(3, 4), 2), "RB.z": (2000, 2), "RB.rx": (rot, 0), "RB.ry": (rot, 1)}
    for lab, (node, c) in where.items():
        got = modal[car.dof_labels.index(lab)]
        assert got == pytest.approx(static[node][c], rel=2e-4), lab
    assert rep.gravity_modal_ratio["z"] == pytest.approx(1.0, abs=1e-4)
    free = total_kg - EDGE_LOAD_KG
    kept = float(np.sum(np.asarray(car.participation)[:, 0] ** 2))
    assert 0.95 * free < kept < free, (kept, free)
    assert rep.kept_fraction["z"] == pytest.approx(kept / total_kg, rel=1e-9)
    np.testing.assert_allclose(np.asarray(car.natural_frequency_hz)[:20], f_fe[:20], rtol=1e-6)


# --------------------------------------------------------------------------- solids and beams
@pytest.mark.calculix
@needs_ccx
def test_solid_bar_with_masses_on_a_rigid_body_and_an_equation(tmp_path):
    """The C3D8 bar (1.296 kg) with 0.3 kg on a tip rigid body's node and 0.2 kg on an equation
    node, modes to 20 kHz (18 modes), interface at the rigid body's reference (x, y, z) and a
    mid-span top node (x, y, z): along each base direction the modal sum equals CalculiX's
    static gravity deflection on the DOFs that move, to 2e-3 (measured 2e-6 .. 4e-4 but for
    MID.y under z gravity 1.7e-3, a small cross term) and the kept effective mass is below the free
    mass 1.796 - 0.054 kg (the clamped face's 2 element masses of 0.027 kg; measured 93.97 %,
    95.68 %, 96.09 % of the total). On solids CalculiX took the loads on dependent DOFs right
    (same numbers before the fix): this guards that the transfer changes nothing there."""
    deck = _bar_deck(tmp_path / "bar.inp")
    mid = _bid(6, 1, NZ)
    pts = [InterfacePoint("TIP", node=BAR_REF, dofs=("x", "y", "z")), InterfacePoint("MID", node=mid, dofs=("x", "y", "z"))]
    car, rep = build_deck_carrier(deck, pts, 20000.0, directions=("x", "y", "z"), damping=0.01)
    static = _static_gravity(deck, "EBAR, EMP, EME", [BAR_REF, mid])
    free = 1.296 + 0.5 - 2 * 1.296 / 48
    for k in range(3):
        modal = _modal_sum(car, k)
        for i, lab in enumerate(car.dof_labels):
            node = BAR_REF if lab.startswith("TIP") else mid
            ref = static[k][node]["xyz".index(lab[-1])]
            if abs(ref) > 1e-3 * max(abs(v) for v in static[k][node]):
                assert modal[i] == pytest.approx(ref, rel=2e-3), ("xyz"[k], lab)
        assert float(np.sum(np.asarray(car.participation)[:, k] ** 2)) < free


@pytest.mark.calculix
@needs_ccx
def test_beam_with_masses_on_a_rigid_body_and_an_equation(tmp_path):
    """The B32 cantilever (1.56 kg) with 0.4 kg on a tip rigid body's node and 0.2 kg tied to
    the mid node, modes to 3 kHz (24), interface TIP (the reference, y, z) and MID (node 33,
    y, z): the modal sum equals CalculiX's static gravity deflection along y and z to 1e-4
    (measured gravity ratio 1.000001; the beam took the loads right before the fix too)."""
    deck = _beam_deck(tmp_path / "beam.inp")
    pts = [InterfacePoint("TIP", node=1001, dofs=("y", "z")), InterfacePoint("MID", node=33, dofs=("y", "z"))]
    car, rep = build_deck_carrier(deck, pts, 3000.0, directions=("y", "z"), damping=0.01)
    static = _static_gravity(deck, "EBEAM, EM1, EM2", [1001, 33])
    for k, d in enumerate("yz"):
        modal = _modal_sum(car, k)
        for i, lab in enumerate(car.dof_labels):
            if lab.endswith(d):
                ref = static["xyz".index(d)][1001 if lab.startswith("TIP") else 33]["xyz".index(d)]
                assert modal[i] == pytest.approx(ref, rel=1e-4), (d, lab)
    assert rep.mass_kg == pytest.approx(1.56 + 0.6, rel=1e-6)


# --------------------------------------------------------------------------- converter (for helper HD)
def test_rbe3_on_collinear_grids_is_an_error(tmp_path):
    """Three RBE3 grids on one line (y = 0.3 x in the plate's plane) and a reference off it: the
    rotation about the line is undetermined, so neither REFC = 123456 nor REFC = 123 (the
    reference's translations depend on that rotation) defines the reference motion. Expected: an
    InputError naming the RBE3 (before the fix: REFC 123456 converted silently, np.linalg.solve did
    not see the singular matrix through round-off, and REFC 123 took a least-squares fit). A
    reference ON the line with REFC 123 is determined (a rotation about the line moves no point
    of it) and converts."""
    pytest.importorskip("pyNastran")
    from impmob_uq.fe.nastran_bdf import convert_bdf

    for refc in ("123456", "123"):
        lines = ["SOL 103", "CEND", "BEGIN BULK"]
        for j in range(3):
            for i in range(5):
                lines.append(f"GRID,{1 + i + 5 * j},,{0.1 * i:.2f},{0.1 * j:.2f},0.")
        e = 1
        for j in range(2):
            for i in range(4):
                a = 1 + i + 5 * j
                lines.append(f"CQUAD4,{e},1,{a},{a + 1},{a + 6},{a + 5}")
                e += 1
        lines += ["PSHELL,1,1,0.004,1,,1", "MAT1,1,7.e10,,0.33,2700.", "SPC1,1,123456,1,6,11",
                  "GRID,201,,0.1,0.03,0.", "GRID,202,,0.3,0.09,0.", "GRID,203,,0.7,0.21,0.", "GRID,100,,0.2,0.1,0.05",
                  f"RBE3,101,,100,{refc},1.,123,201,202,203", "ENDDATA"]
        bdf = tmp_path / f"c{refc}.bdf"
        bdf.write_text("\n".join(lines) + "\n")
        with pytest.raises(InputError, match=r"RBE3 101: .*collinear or too few.*do not define the reference GRID 100"):
            convert_bdf(bdf, tmp_path / f"out{refc}", units="m-N-s")
    on_line = bdf.read_text().replace("GRID,100,,0.2,0.1,0.05", "GRID,100,,0.5,0.15,0.").replace(
        "RBE3,101,,100,123,", "RBE3,101,,100,123,")
    bdf.write_text(on_line)
    conv = convert_bdf(bdf, tmp_path / "on_line", units="m-N-s")
    assert "*EQUATION" in conv.inp_path.read_text()
