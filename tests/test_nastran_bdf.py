"""Nastran BDF -> CalculiX conversion (impmob_uq.fe.nastran_bdf).

Oracles: the real NX Nastran run of tests/data/nastran/plate_py (frequencies and eigenvectors
from its OP2), closed forms (Euler-Bernoulli cantilever, spring-mass sqrt(k/m), massless rod with
a tip mass) and direct assemblies of small rigid-body systems (6x6 rigid stiffness and mass).
"""

from __future__ import annotations

import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.errors import InputError

pytest.importorskip("pyNastran")

from impmob_uq.fe.calculix import parse_dat, run_ccx
from impmob_uq.fe.nastran_bdf import BdfCardError, convert_bdf, unit_system

DATA = Path(__file__).parent / "data" / "nastran"
needs_ccx = pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx not installed")


def _deck(tmp_path, bulk: str, case: str = "", name: str = "t.bdf", ballast: bool = False) -> Path:
    text = ("SOL 103\nCEND\n" + textwrap.dedent(case) + "BEGIN BULK\n" + textwrap.dedent(bulk).strip() + "\n"
            + (_ballast() + "\n" if ballast else "") + "ENDDATA\n")
    tmp_path.mkdir(parents=True, exist_ok=True)
    p = tmp_path / name
    p.write_text(text)
    return p


def _ballast(n: int = 10) -> str:
    """n grids with 1 kg on grounded 1e12 N/m springs (modes near 160 kHz): ARPACK in CalculiX needs
    more DOFs than about twice the modes asked for, which a tiny spring-mass deck does not have."""
    lines = []
    for i in range(n):
        g = 9001 + i
        lines.append(f"GRID,{g},,{10.0 + i},10.,10.")
        lines.append(f"CONM2,{g},{g},,1.")
        lines += [f"CELAS2,{g * 10 + c},1.e12,{g},{c}" for c in (1, 2, 3)]
    return "\n".join(lines)


def _modes(conv, nev: int, nset: str = "NGRID"):
    deck = conv.inp_path.read_text() + f"*STEP\n*FREQUENCY\n{nev}\n*NODE PRINT, NSET={nset}\nU\n*END STEP\n"
    d = parse_dat(run_ccx(deck, timeout_s=300).dat)
    return d.frequency_hz[0], d.mode_displacements[0]


def _rigid(points, ref):
    """Rigid-body transformation (3 per point, 6): u = t + theta x (x - ref)."""
    rows = []
    for p in points:
        r = np.asarray(p, float) - ref
        rows.append(np.hstack([np.eye(3), -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])]))
    return np.vstack(rows)


# --------------------------------------------------------------------------- the real plate
@needs_ccx
def test_plate_py_converted_matches_nx_nastran(tmp_path):
    """plate_py.dat (Femap/NX, in-lbf-s, 200 CQUAD4, free-free) -> S4 -> CalculiX: elastic
    frequencies within 1.5 % of NX Nastran's (measured +0.13, +0.99, +1.14, +0.15 %) and MAC >=
    0.99 (measured >= 0.99985) against NX's eigenvectors (translations at all 231 GRIDs)."""
    from impmob_uq.io.nastran import pynastran, quiet

    op2 = pynastran("op2.op2")

    conv = convert_bdf(DATA / "plate_py.dat", tmp_path, units="in-lbf-s")
    assert conv.element_counts == {"S4": 200}
    assert conv.skipped == {"EIGRL": 1, "ENDDATA": 1, "MAT4": 1, "PARAM": 6}
    assert "S4R" not in conv.inp_path.read_text()
    # mass: rho t A = 7.3315e-4 lbf s^2/in^4 * 0.125 in * 2 in^2, in kg
    assert conv.mass_kg == pytest.approx(7.3315e-4 * 0.125 * 2.0 * unit_system("in-lbf-s").mass_kg, rel=1e-9)
    f, shapes = _modes(conv, 10)
    with quiet():
        res = op2.read_op2(str(DATA / "plate_py.op2"), debug=None)
    ev = res.eigenvectors[1]
    f_nx = np.sqrt(np.abs(ev.eigns)) / (2 * np.pi)
    assert np.all(f[:6] < 1.0) and np.all(f_nx[:6] < 1.0)  # six rigid-body modes first
    nids = ev.node_gridtype[:, 0]
    for k in range(6, 10):
        assert f[k] / f_nx[k] - 1 == pytest.approx(0.0, abs=0.015), (k + 1, f[k], f_nx[k])
        a = np.array([shapes[k + 1][n] for n in nids]).ravel()
        b = ev.data[k, :, :3].astype(float).ravel()
        assert (a @ b) ** 2 / ((a @ a) * (b @ b)) >= 0.99


# --------------------------------------------------------------------------- cards
@needs_ccx
def test_cbar_cantilever_pbarl_and_pbar_match_euler_bernoulli(tmp_path):
    """Steel bar 1 m, 20 CBARs along x, v = y, fixed at x = 0. BAR 20 x 10 mm: I1, I2 from
    pyNastran (I1 = 1.667e-9 m^4, bending in plane 1, i.e. along the element y = v; I2 = 6.667e-9
    m^4); first bending frequency in each plane within 1 % of Euler-Bernoulli
    1.8751^2/(2 pi) sqrt(E I / (rho A L^4)) (8.38 and 16.76 Hz), and the first mode moves along y. The PBAR with the same
    A, I1, I2 gives the same frequencies. (Ballast grids of the helper add modes far above.)"""
    e, rho = 2.1e11, 7800.0
    grids = "\n".join(f"GRID,{i + 1},,{i * 0.05},0.,0." for i in range(21))
    bars = "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0." for i in range(20))
    common = f"{grids}\n{bars}\nMAT1,1,{e},,0.3,{rho}\nSPC1,1,123456,1\n"
    freqs = {}
    for kind, prop in (("pbarl", "PBARL,1,1,,BAR\n,0.02,0.01"),
                       ("pbar", f"PBAR,1,1,2.e-4,{0.01**3 * 0.02 / 12},{0.02**3 * 0.01 / 12},1.e-9")):
        conv = convert_bdf(_deck(tmp_path / kind, common + prop, "SPC = 1\n"), tmp_path / kind, units="m-N-s")
        assert conv.element_counts == {"B32R": 20}
        assert conv.mass_kg == pytest.approx(rho * 2e-4 * 1.0, rel=1e-9)
        f, shapes = _modes(conv, 4)
        freqs[kind] = f
        tip = np.array(shapes[1][21])
        assert abs(tip[1]) > 100 * abs(tip[2])  # the small I1 is bending in plane 1 (x, v = y)
    a = 2e-4

    def fb(i):
        return 1.8751**2 / (2 * np.pi) * np.sqrt(e * i / (rho * a))

    i_small, i_big = 0.02 * 0.01**3 / 12, 0.01 * 0.02**3 / 12
    for f in freqs.values():
        assert f[0] == pytest.approx(fb(i_small), rel=0.01)
        assert f[1] == pytest.approx(fb(i_big), rel=0.01)
    np.testing.assert_allclose(freqs["pbar"][:2], freqs["pbarl"][:2], rtol=2e-3)


@needs_ccx
def test_celas2_spring_mass_and_spc1(tmp_path):
    """CELAS2 k = 4e4 N/m (x) and 9e4 N/m (y) from a held grid to a grid with a 10 kg CONM2
    (held in z): f = sqrt(k/m)/(2 pi) = 10.066 and 15.100 Hz."""
    bulk = """
    GRID,1,,0.,0.,0.
    GRID,2,,1.,0.,0.
    CELAS2,10,4.e4,1,1,2,1
    CELAS2,11,9.e4,2,2,1,2
    CONM2,20,2,,10.
    SPC1,1,123,1
    SPC1,1,3,2
    """
    conv = convert_bdf(_deck(tmp_path, bulk, "SPC = 1\n", ballast=True), tmp_path, units="m-N-s")
    f, _ = _modes(conv, 2)
    np.testing.assert_allclose(f, np.sqrt(np.array([4e4, 9e4]) / 10.0) / (2 * np.pi), rtol=1e-5)
    assert conv.constrained == {1: "123", 2: "3"}
    assert conv.conm2[0][:3] == (20, 2, 10.0)


@needs_ccx
def test_cbush_grounded_three_directions_and_units(tmp_path):
    """Grounded CBUSH K1, K2, K3 = 1, 4, 9 lbf/in (CID 0) on a 0.01 lbf s^2/in CONM2 with
    PARAM,WTMASS = 2: masses 0.02 lbf s^2/in = 3.5025 kg; frequencies sqrt(K_i / m) / (2 pi) =
    1.125, 2.251, 3.376 Hz (the same numbers in any consistent unit system)."""
    bulk = """
    PARAM,WTMASS,2.
    GRID,1,,0.,0.,0.
    CBUSH,10,11,1,,,,,0
    PBUSH,11,K,1.,4.,9.
    CONM2,20,1,,0.01
    """
    conv = convert_bdf(_deck(tmp_path, bulk, ballast=True), tmp_path, units="in-lbf-s")
    assert conv.wtmass == 2.0
    assert conv.conm2[0][2] == pytest.approx(0.02 * unit_system("in-lbf-s").mass_kg, rel=1e-12)
    f, _ = _modes(conv, 2)
    np.testing.assert_allclose(f, np.sqrt(np.array([1.0, 4.0]) / 0.02) / (2 * np.pi), rtol=1e-5)


@needs_ccx
def test_crod_massless_with_tip_mass(tmp_path):
    """CONROD and CROD (massless, E A / L = 2e11 * 1e-4 / 2 = 1e7 N/m each, two in series along x
    -> 5e6 N/m) with a 50 kg tip CONM2: f = sqrt(k/m)/(2 pi) = 50.33 Hz."""
    bulk = """
    GRID,1,,0.,0.,0.
    GRID,2,,2.,0.,0.
    GRID,3,,4.,0.,0.
    CONROD,10,1,2,1,1.e-4
    CROD,11,12,2,3
    PROD,12,1,1.e-4
    MAT1,1,2.e11,,0.3,0.
    CONM2,20,3,,50.
    CELAS2,30,1.e9,2,3
    CELAS2,31,1.e9,3,3
    SPC1,1,123,1
    SPC1,1,2,2,3
    """
    conv = convert_bdf(_deck(tmp_path, bulk, "SPC = 1\n", ballast=True), tmp_path, units="m-N-s")
    assert conv.element_counts == {"T3D2": 2, "MASS": 11, "SPRING1": 32}
    f, _ = _modes(conv, 1)
    assert f[0] == pytest.approx(np.sqrt(5e6 / 50.0) / (2 * np.pi), rel=1e-5)


def _rigid_body_oracle(points, k, hub, mass, cg, inertia):
    """Six frequencies of a rigid body on grounded springs k (x, y, z at each point) carrying a
    mass with CG and inertia tensor about the CG: direct 6x6 assembly about the hub."""
    d = _rigid(points, hub)
    kk = d.T @ (k * d)
    dc = _rigid([cg], hub)
    mm = dc.T @ (mass * dc)
    mm[3:, 3:] += inertia
    lam = np.linalg.eigvals(np.linalg.solve(mm, kk)).real
    return np.sort(np.sqrt(lam)) / (2 * np.pi)


POINTS = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.8, 0.0), (0.3, 0.2, 0.5)]


@needs_ccx
def test_rbe2_conm2_offset_and_inertia_rigid_body(tmp_path):
    """A CONM2 (12 kg, offset (0.1, 0.2, 0.3) m, full inertia tensor with products) on the hub of
    an RBE2 (CM 123456) tying four grids, each on grounded CELAS1 springs in x, y, z: the six
    CalculiX frequencies equal those of the directly assembled 6x6 rigid body (K = sum D^T k D,
    M from mass, CG and inertia) to 1e-4."""
    k = 1.0e5
    hub = np.array([0.2, 0.3, 0.1])
    grids = "\n".join(f"GRID,{i + 1},,{p[0]},{p[1]},{p[2]}" for i, p in enumerate(POINTS))
    springs = "\n".join(f"CELAS1,{100 + 3 * i + c},1,{i + 1},{c + 1}" for i in range(4) for c in range(3))
    text = "\n".join([grids, f"GRID,9,,{hub[0]},{hub[1]},{hub[2]}", f"PELAS,1,{k}", "RBE2,50,9,123456,1,2,3,4",
                      "CONM2,60,9,0,12.,0.1,0.2,0.3,,+C1", "+C1,0.8,0.05,0.6,-0.04,0.03,0.5", springs])
    conv = convert_bdf(_deck(tmp_path, text, ballast=True), tmp_path, units="m-N-s")
    eid, grid, m, cg, inertia = next(c for c in conv.conm2 if c[0] == 60)
    assert (eid, grid, m) == (60, 9, 12.0)
    np.testing.assert_allclose(cg, hub + [0.1, 0.2, 0.3])
    # Nastran's CONM2 matrix holds -I21, -I31, -I32 off the diagonal
    np.testing.assert_allclose(inertia, [[0.8, -0.05, 0.04], [-0.05, 0.6, -0.03], [0.04, -0.03, 0.5]])
    f, _ = _modes(conv, 6)
    oracle = _rigid_body_oracle(POINTS, k, hub, 12.0, cg, inertia)
    np.testing.assert_allclose(f, oracle, rtol=1e-4)


@needs_ccx
def test_rbe3_mass_on_reference_and_offset_mass(tmp_path):
    """RBE3 (REFC 123456, equal weights, dependents 123) from a reference grid at the centroid
    of three grids on grounded springs k: a point mass m on the reference moves with the mean
    translation, so its translation modes are sqrt(3 k / m)/(2 pi) (three equal frequencies).
    With an offset CONM2 with inertia instead, the frequencies equal the direct assembly with
    Nastran's RBE3 rigid fit (weighted least squares) to 1e-4."""
    k, m = 3.0e4, 5.0
    pts = [(0.0, 0.0, 0.0), (0.6, 0.0, 0.0), (0.0, 0.9, 0.0)]
    ref = np.mean(pts, axis=0)
    grids = "\n".join(f"GRID,{i + 1},,{p[0]},{p[1]},{p[2]}" for i, p in enumerate(pts))
    springs = "\n".join(f"CELAS1,{100 + 3 * i + c},1,{i + 1},{c + 1}" for i in range(3) for c in range(3))
    base = f"{grids}\nGRID,9,,{ref[0]},{ref[1]},{ref[2]}\nPELAS,1,{k}\nRBE3,50,,9,123456,1.,123,1,2,+R\n+R,3\n{springs}\n"
    conv = convert_bdf(_deck(tmp_path / "a", base + f"CONM2,60,9,,{m}\n", ballast=True), tmp_path / "a", units="m-N-s")
    f, _ = _modes(conv, 3)
    np.testing.assert_allclose(f, np.sqrt(3 * k / m) / (2 * np.pi), rtol=1e-5)
    # offset mass with inertia on the reference
    text = base + "CONM2,60,9,0,8.,0.05,-0.1,0.4,,+C1\n+C1,0.3,0.,0.2,0.,0.,0.25\n"
    conv = convert_bdf(_deck(tmp_path / "b", text, ballast=True), tmp_path / "b", units="m-N-s")
    _, _, mass, cg, inertia = next(c for c in conv.conm2 if c[0] == 60)
    f, _ = _modes(conv, 6)
    # direct assembly: dependent translations u (9) -> reference motion q = (G^T G)^-1 G^T u
    g = _rigid(pts, ref)
    fit = np.linalg.solve(g.T @ g, g.T)
    dc = _rigid([cg], ref)
    m6 = dc.T @ (mass * dc)
    m6[3:, 3:] += inertia
    mu = fit.T @ m6 @ fit
    lam = np.linalg.eigvals(np.linalg.solve(k * np.eye(9), mu)).real  # 1/omega^2
    lam = np.sort(lam[lam > 1e-12 * lam.max()])[::-1]
    np.testing.assert_allclose(f, 1 / np.sqrt(lam) / (2 * np.pi), rtol=1e-4)


def test_grid_cp_frames_and_units(tmp_path):
    """GRID positions in a cylindrical CP frame (r, theta [deg], z) come out in the basic frame
    and in metres: r = 100 mm, theta = 30 deg, z = 50 mm in a CORD2C whose origin is (0, 0, 10) mm."""
    bulk = """
    CORD2C,5,,0.,0.,10.,0.,0.,11.,+C
    +C,1.,0.,10.
    GRID,1,5,100.,30.,50.
    CONM2,2,1,,1.e-3
    """
    conv = convert_bdf(_deck(tmp_path, bulk), tmp_path, units="mm-N-t")
    x = conv.grid_position_m(1)
    np.testing.assert_allclose(x, [0.1 * np.cos(np.pi / 6), 0.1 * np.sin(np.pi / 6), 0.06], atol=1e-12)
    assert conv.mass_kg == pytest.approx(1.0)  # 1e-3 t


# --------------------------------------------------------------------------- bad input
def test_unsupported_structural_cards_listed_in_one_error(tmp_path):
    bulk = """
    GRID,1,,0.,0.,0.
    GRID,2,,1.,0.,0.
    GRID,3,,1.,1.,0.
    GRID,4,,0.,1.,0.
    CQUAD8,1,1,1,2,3,4
    CQUAD8,2,1,1,2,3,4
    CMASS1,3,5,1,1
    PMASS,5,1.
    PSHELL,1,1,0.01,1
    MAT1,1,7.e10,,0.3,2700.
    FORCE,9,1,,1.,0.,0.,1.
    """
    with pytest.raises(BdfCardError) as err:
        convert_bdf(_deck(tmp_path, bulk), tmp_path, units="m-N-s")
    msg = str(err.value)
    assert "CQUAD8 x2" in msg and "CMASS1 x1" in msg and "PMASS x1" in msg
    assert "FORCE" not in msg.split("supported:")[0]
    assert isinstance(err.value, InputError)


def test_skipped_cards_are_noted(tmp_path):
    bulk = """
    GRID,1,,0.,0.,0.
    CONM2,2,1,,3.
    FORCE,9,1,,1.,0.,0.,1.
    EIGRL,1,,,5
    TABLED1,7,,,,,,,,+T
    +T,0.,1.,100.,1.,ENDT
    """
    conv = convert_bdf(_deck(tmp_path, bulk), tmp_path, units="m-N-s")
    assert conv.skipped == {"EIGRL": 1, "ENDDATA": 1, "FORCE": 1, "TABLED1": 1}
    assert any("FORCE x1" in n for n in conv.notes)


def test_unknown_units_and_missing_file(tmp_path):
    with pytest.raises(InputError, match="units"):
        unit_system("furlong-stone-fortnight")
    with pytest.raises(InputError, match="does not exist"):
        convert_bdf(tmp_path / "none.bdf", tmp_path, units="m-N-s")


def test_conm2_offset_on_plain_grid_is_refused(tmp_path):
    bulk = """
    GRID,1,,0.,0.,0.
    CONM2,2,1,,3.,0.,0.,0.1
    """
    with pytest.raises(BdfCardError, match="CONM2 2: offset"):
        convert_bdf(_deck(tmp_path, bulk), tmp_path, units="m-N-s")


@needs_ccx
@pytest.mark.parametrize("section, dims", [("BOX", "0.04,0.02,0.002,0.003"), ("TUBE", "0.015,0.012"),
                                           ("ROD", "0.01")])
def test_pbarl_sections_match_euler_bernoulli(tmp_path, section, dims):
    """PBARL BOX / TUBE / ROD cantilevers (1 m, 20 CBARs, v = y): the first bending frequency in
    each plane within 2 % of Euler-Bernoulli with pyNastran's I1, I2 and area (plane 1 moves
    along y); the mass is rho A L. Measured: BOX and TUBE within 0.5 %, ROD +1.7 % (CalculiX
    expands the solid circle to a coarse brick section)."""
    from impmob_uq.io.nastran import pynastran, quiet

    e, rho = 7.0e10, 2700.0
    grids = "\n".join(f"GRID,{i + 1},,{i * 0.05},0.,0." for i in range(21))
    bars = "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0." for i in range(20))
    bulk = f"{grids}\n{bars}\nMAT1,1,{e},,0.33,{rho}\nSPC1,1,123456,1\nPBARL,1,1,,{section}\n,{dims}\n"
    conv = convert_bdf(_deck(tmp_path, bulk, "SPC = 1\n"), tmp_path, units="m-N-s")
    with quiet():
        model = pynastran("bdf.bdf").read_bdf(str(tmp_path / "t.bdf"), debug=None)
    prop = model.properties[1]
    i1, i2, area = float(prop.I1()), float(prop.I2()), float(prop.Area())
    assert conv.mass_kg == pytest.approx(rho * area, rel=1e-9)
    f, shapes = _modes(conv, 4)

    def fb(i):
        return 1.8751**2 / (2 * np.pi) * np.sqrt(e * i / (rho * area))

    if abs(i1 - i2) <= 1e-9 * i1:  # round sections: a degenerate pair in any direction
        np.testing.assert_allclose(f[:2], fb(i1), rtol=0.02)
        return
    along = {}
    for k in range(4):
        tip = np.abs(np.array(shapes[k + 1][21]))
        if tip[1] > 100 * tip[2] and "y" not in along:
            along["y"] = f[k]
        elif tip[2] > 100 * tip[1] and "z" not in along:
            along["z"] = f[k]
    assert along["y"] == pytest.approx(fb(i1), rel=0.02)
    assert along["z"] == pytest.approx(fb(i2), rel=0.02)


@needs_ccx
def test_spc_in_a_rotated_cd_frame(tmp_path):
    """A massless CROD along x (E A / L = 1e6 N/m) to a 10 kg CONM2 on a grid whose CD frame is
    turned 45 deg about z, held in its local 2 and 3: the mass moves along the frame's 1-axis,
    where the rod's stiffness is k cos^2 45 = k / 2: f = sqrt(k / (2 m)) / (2 pi) = 35.59 Hz."""
    bulk = """
    CORD2R,7,,0.,0.,0.,0.,0.,1.,+C
    +C,1.,1.,0.
    GRID,1,,0.,0.,0.
    GRID,2,,1.,0.,0.,7
    CONROD,10,1,2,1,1.e-5
    MAT1,1,1.e11,,0.3,0.
    CONM2,20,2,,10.
    SPC1,1,123,1
    SPC1,1,23,2
    """
    conv = convert_bdf(_deck(tmp_path, bulk, "SPC = 1\n", ballast=True), tmp_path, units="m-N-s")
    assert "*TRANSFORM, NSET=TR2, TYPE=R" in conv.inp_path.read_text()
    f, _ = _modes(conv, 1)
    assert f[0] == pytest.approx(np.sqrt(1e6 / 20.0) / (2 * np.pi), rel=1e-5)


@needs_ccx
def test_shells_nsm_ctria3_and_unit_invariance(tmp_path):
    """A 0.4 x 0.3 m aluminium plate of 12 CQUAD4 + 24 CTRIA3 (4 mm, NSM 2 kg/m^2), clamped on
    one edge: mass (rho t + NSM) A = 2.4528 kg; the same deck written in mm-N-t gives the same
    SI mass and frequencies (to 1e-6)."""
    def bulk(scale, nsm, e, rho):
        lines = []
        nx, ny = 6, 4
        for j in range(ny + 1):
            for i in range(nx + 1):
                lines.append(f"GRID,{j * (nx + 1) + i + 1},,{i * 0.4 / nx * scale},{j * 0.3 / ny * scale},0.")
        eid = 1
        for j in range(ny):
            for i in range(nx):
                n1 = j * (nx + 1) + i + 1
                n2, n3, n4 = n1 + 1, n1 + nx + 2, n1 + nx + 1
                if i < nx // 2:
                    lines.append(f"CQUAD4,{eid},1,{n1},{n2},{n3},{n4}")
                    eid += 1
                else:
                    lines.append(f"CTRIA3,{eid},1,{n1},{n2},{n3}")
                    lines.append(f"CTRIA3,{eid + 1},1,{n1},{n3},{n4}")
                    eid += 2
        lines.append(f"PSHELL,1,1,{0.004 * scale},1,,,,{nsm}")
        lines.append(f"MAT1,1,{e},,0.33,{rho}")
        lines.append("SPC1,1,123456," + ",".join(str(j * (nx + 1) + 1) for j in range(ny + 1)))
        return "\n".join(lines)

    si = convert_bdf(_deck(tmp_path / "si", bulk(1.0, 2.0, 7e10, 2700.0), "SPC = 1\n"), tmp_path / "si",
                     units="m-N-s")
    mm = convert_bdf(_deck(tmp_path / "mm", bulk(1e3, 2.0e-9, 7e4, 2.7e-9), "SPC = 1\n"), tmp_path / "mm",
                     units="mm-N-t")
    assert si.element_counts == {"S4": 12, "S3": 24}
    assert si.mass_kg == pytest.approx((2700 * 0.004 + 2.0) * 0.12, rel=1e-9)
    assert mm.mass_kg == pytest.approx(si.mass_kg, rel=1e-9)
    f_si, _ = _modes(si, 4)
    f_mm, _ = _modes(mm, 4)
    np.testing.assert_allclose(f_mm, f_si, rtol=1e-6)


@needs_ccx
def test_pshell_sandwich_12i_t3_is_the_equivalent_shell(tmp_path):
    """A cantilevered strip (0.6 x 0.1 m, 12 x 2 CQUAD4) with PSHELL 12I/T^3 = 4: bending stiffness
    4x, membrane stiffness and mass unchanged, so the first bending frequency doubles (within
    0.5 %; nu = 0 so that the thicker equivalent shell has no other plate effect) and the
    in-plane (axial) mode does not move (to 0.1 %); a MID2 with twice MID1's modulus and
    12I/T^3 = 2 is the same plate."""
    def bulk(ratio, mid2="1", extra=""):
        lines = []
        nx, ny = 12, 2
        for j in range(ny + 1):
            for i in range(nx + 1):
                lines.append(f"GRID,{j * (nx + 1) + i + 1},,{i * 0.05},{j * 0.05},0.")
        for j in range(ny):
            for i in range(nx):
                n1 = j * (nx + 1) + i + 1
                lines.append(f"CQUAD4,{j * nx + i + 1},1,{n1},{n1 + 1},{n1 + nx + 2},{n1 + nx + 1}")
        lines.append(f"PSHELL,1,1,0.002,{mid2},{ratio}")
        lines.append("MAT1,1,7.e10,,0.,2700.")  # nu = 0: no plate/beam (anticlastic) effect of the thickness
        lines.append(extra)
        lines.append("SPC1,1,123456," + ",".join(str(j * (nx + 1) + 1) for j in range(ny + 1)))
        return "\n".join(lines)

    case = "SPC = 1\n"
    base = convert_bdf(_deck(tmp_path / "a", bulk(1.0), case), tmp_path / "a", units="m-N-s")
    sand = convert_bdf(_deck(tmp_path / "b", bulk(4.0), case), tmp_path / "b", units="m-N-s")
    mid2 = convert_bdf(_deck(tmp_path / "c", bulk(2.0, "2", "MAT1,2,1.4e11,,0.,0."), case), tmp_path / "c",
                       units="m-N-s")
    assert sand.mass_kg == pytest.approx(base.mass_kg, rel=1e-12) == pytest.approx(2700 * 0.002 * 0.06)
    assert any("12I/T^3" in n for n in sand.notes)
    nev = 40
    fa, sa = _modes(base, nev)
    fb, _ = _modes(sand, nev)
    fc, _ = _modes(mid2, nev)
    assert fb[0] / fa[0] == pytest.approx(2.0, rel=0.005)
    np.testing.assert_allclose(fc, fb, rtol=1e-6)

    def axial(f, shapes):  # the first mode whose tip moves mostly along x
        for k in range(len(f)):
            tip = np.abs(np.array(shapes[k + 1][13]))
            if tip[0] > 10 * max(tip[1], tip[2]):
                return f[k]
        raise AssertionError("no axial mode")

    _, sb = _modes(sand, nev)
    assert axial(fb, sb) == pytest.approx(axial(fa, sa), rel=1e-3)


def test_conm2_skip_keeps_their_grids_and_lists_them(tmp_path):
    bulk = """
    GRID,1,,0.,0.,0.
    GRID,2,,1.,0.,0.
    CONROD,10,1,2,1,1.e-4
    MAT1,1,2.e11,,0.3,7800.
    CONM2,20,2,,5.,0.,0.,0.1
    """
    conv = convert_bdf(_deck(tmp_path, bulk), tmp_path, units="m-N-s", conm2="skip")
    text = conv.inp_path.read_text()
    assert "TYPE=MASS" not in text and "*NSET, NSET=CONM2_20\n2" in text
    assert "*ELSET, ELSET=ESTRUCT\n10" in text
    assert conv.mass_kg == pytest.approx(7800 * 1e-4)
    eid, grid, m, cg, _ = conv.conm2[0]
    assert (eid, grid, m) == (20, 2, 5.0) and cg[2] == pytest.approx(0.1)
    with pytest.raises(InputError, match="conm2"):
        convert_bdf(_deck(tmp_path, bulk), tmp_path, units="m-N-s", conm2="drop")


BUS = Path(__file__).parents[1] / "studies" / "bus_bdf"


def test_bus_deck_converts(tmp_path):
    """The shipped bus deck (mm-N-t): 380 CQUAD4 + 8 CTRIA3, 32 CBAR, 5 RBE2 + 3 RBE3, 8 CONM2
    (72 kg); structure 31.137 kg: panels (100 kg/m^3 * 12 mm + 2.5 kg/m^2) * 5.8 m^2 = 21.46 kg,
    ring 2700 kg/m^3 * 896 mm^2 * 4 m = 9.677 kg; the deck is what make_bus.py writes."""
    import importlib.util

    spec = importlib.util.spec_from_file_location("make_bus", BUS / "make_bus.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert mod.build()[0] == (BUS / "bus.bdf").read_text()
    conv = convert_bdf(BUS / "bus.bdf", tmp_path, units="mm-N-t")
    assert conv.element_counts == {"S4": 380, "S3": 8, "B32R": 32, "MASS": 48}
    assert conv.cards["RBE2"] == 5 and conv.cards["RBE3"] == 3 and len(conv.conm2) == 8
    panels = (100 * 0.012 + 2.5) * (4 * 1.0 * 1.2 + 1.0)
    ring = 2700 * (60 * 60 - 52 * 52) * 1e-6 * 4.0
    assert conv.structural_mass_kg == pytest.approx(panels + ring, rel=1e-9)
    assert sum(c[2] for c in conv.conm2) == pytest.approx(72.0)
    assert conv.mass_kg == pytest.approx(panels + ring + 72.0, rel=1e-9)
    assert conv.constrained == {g: "123456" for g in (1, 5, 9, 13, 17, 21, 25, 29)}


@needs_ccx
@pytest.mark.slow
def test_bus_impedance_mobility_matches_coupled_calculix(tmp_path):
    """The bus deck converted (boxes left out), its carrier built at the eight box grids (x, y, z;
    modes to 600 Hz = 3x the 200 Hz top, damped static residual), the boxes as 3-DOF
    spring-masses (CONM2 masses, 45-160 Hz): the interface acceleration rms of every box along
    every base axis agrees with the coupled CalculiX run (coupled modes to 600 Hz, Rayleigh
    beta K damping in both) within 1 % (studies/bus_bdf/validation.md has the table; measured
    within 0.3 %). Several minutes of CalculiX."""
    import importlib.util

    import sys

    spec = importlib.util.spec_from_file_location("validate_bus", BUS / "validate_bus.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules["validate_bus"] = mod  # its dataclass looks itself up there
    spec.loader.exec_module(mod)
    v = mod.validate(tmp_path, points_per_interval=4)
    assert len(v.table) == 24
    worst = max(abs(r[4]) for r in v.table)
    assert worst < 1.0, mod.table_markdown(v)
