"""PCOMP, MAT8 and shell offsets through the Nastran -> CalculiX converter
(impmob_uq.fe.nastran_bdf with impmob_uq.fe.nastran_laminate).

Oracles (none from the converter): the Navier closed form of a simply supported specially
orthotropic plate with D from classical lamination theory computed here from the ply data; the
homogeneous PSHELL of the same total thickness; the classical (Kirchhoff) sandwich plate; the
same eccentric strip modelled with its GRIDs moved to the offset mid-surface.
"""

from __future__ import annotations

import shutil
import textwrap

import numpy as np
import pytest

pytest.importorskip("pyNastran")

from impmob_uq.fe.calculix import parse_dat, run_ccx
from impmob_uq.fe.nastran_bdf import BdfCardError, convert_bdf

needs_ccx = pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx not installed")

A, B = 0.4, 0.3  # plate [m]


def _deck(path, bulk: str, case: str = "SPC = 1\n"):
    path.mkdir(parents=True, exist_ok=True)
    p = path / "t.bdf"
    p.write_text("SOL 103\nCEND\n" + case + "BEGIN BULK\n" + textwrap.dedent(bulk).strip() + "\nENDDATA\n")
    return p


def _freqs(conv, nev: int):
    deck = conv.inp_path.read_text() + f"*STEP\n*FREQUENCY\n{nev}\n*END STEP\n"
    return np.asarray(parse_dat(run_ccx(deck, timeout_s=300).dat).frequency_hz[0])


def _plate(nx: int, ny: int, prop: str, theta: str = "") -> str:
    """Simply supported plate A x B of CQUAD4 (property 1): w held on the edges, in-plane DOFs
    held everywhere (no in-plane modes), rotations free."""
    lines = []
    for j in range(ny + 1):
        for i in range(nx + 1):
            lines.append(f"GRID,{j * (nx + 1) + i + 1},,{A * i / nx},{B * j / ny},0.")
    for j in range(ny):
        for i in range(nx):
            n1 = j * (nx + 1) + i + 1
            lines.append(f"CQUAD4,{j * nx + i + 1},1,{n1},{n1 + 1},{n1 + nx + 2},{n1 + nx + 1},{theta}")
    edge = [j * (nx + 1) + i + 1 for j in range(ny + 1) for i in range(nx + 1) if i in (0, nx) or j in (0, ny)]
    lines += [f"SPC1,1,3,{g}" for g in edge]
    lines.append(f"SPC1,1,12,1,THRU,{(nx + 1) * (ny + 1)}")
    return "\n".join(lines) + "\n" + textwrap.dedent(prop).strip()


def _qbar(e1, e2, nu12, g12, theta_deg):
    """Plane-stress reduced stiffness of a ply turned by theta (classical lamination theory)."""
    d = 1 - nu12**2 * e2 / e1
    q11, q22, q12, q66 = e1 / d, e2 / d, nu12 * e2 / d, g12
    c, s = np.cos(np.radians(theta_deg)), np.sin(np.radians(theta_deg))
    return np.array([
        [q11 * c**4 + 2 * (q12 + 2 * q66) * s**2 * c**2 + q22 * s**4,
         (q11 + q22 - 4 * q66) * s**2 * c**2 + q12 * (s**4 + c**4), 0.0],
        [(q11 + q22 - 4 * q66) * s**2 * c**2 + q12 * (s**4 + c**4),
         q11 * s**4 + 2 * (q12 + 2 * q66) * s**2 * c**2 + q22 * c**4, 0.0],
        [0.0, 0.0, (q11 + q22 - 2 * q12 - 2 * q66) * s**2 * c**2 + q66 * (s**4 + c**4)],
    ])  # the 16/26 terms vanish for 0 and 90 degree plies (the only ones used here)


def _navier(d, rho_h, n_modes):
    """omega_mn = pi^2 / sqrt(rho h) sqrt(D11 (m/a)^4 + 2 (D12 + 2 D66) (m/a)^2 (n/b)^2 + D22 (n/b)^4) [Hz]."""
    f = []
    for m in range(1, 8):
        for n in range(1, 8):
            w = np.pi**2 / np.sqrt(rho_h) * np.sqrt(d[0, 0] * (m / A) ** 4 + 2 * (d[0, 1] + 2 * d[2, 2])
                                                    * (m / A) ** 2 * (n / B) ** 2 + d[1, 1] * (n / B) ** 4)
            f.append(w / (2 * np.pi))
    return np.sort(f)[:n_modes]


E1, E2, NU12, G12, RHO = 1.4e11, 1.0e10, 0.3, 5.0e9, 1600.0
MAT8 = f"MAT8,8,{E1},{E2},{NU12},{G12},5.e9,3.5e9,{RHO}"


# --------------------------------------------------------------------------- laminate plate
@needs_ccx
def test_cross_ply_plate_matches_navier(tmp_path):
    """[0/90]s carbon plate (PCOMP LAM = SYM, four 0.5 mm MAT8 plies), 0.4 x 0.3 m, simply
    supported, 32 x 24 CQUAD4: the first 8 frequencies within 1 % of the Navier closed form with
    D from classical lamination theory (71.46 Hz first; measured -0.1 to +0.6 %, the (1,3) mode
    the farthest), and the mass is rho h A."""
    t = 0.0005
    conv = convert_bdf(_deck(tmp_path, _plate(32, 24, f"PCOMP,1,,,,,,,SYM\n,8,{t},0.,,8,{t},90.\n{MAT8}")),
                       tmp_path, units="m-N-s")
    assert conv.element_counts == {"S4": 3 * 32 * 24}  # [0, 90 90, 0]: the two middle plies merged
    assert conv.mass_kg == pytest.approx(RHO * 4 * t * A * B, rel=1e-12)
    assert "COMPOSITE" not in conv.inp_path.read_text()
    z = np.arange(-2, 3) * t
    d = sum(_qbar(E1, E2, NU12, G12, th) * (z[k + 1] ** 3 - z[k] ** 3) / 3 for k, th in enumerate([0, 90, 90, 0]))
    ref = _navier(d, RHO * 4 * t, 8)
    assert ref[0] == pytest.approx(71.46, abs=0.01)
    f = _freqs(conv, 8)
    np.testing.assert_allclose(f, ref, rtol=0.01)


@pytest.mark.slow
@needs_ccx
def test_pcomp_of_isotropic_plies_is_the_pshell_of_its_thickness(tmp_path):
    """Three 1 mm aluminium MAT1 plies at 0, 45 and -30 degrees (angles of an isotropic ply do
    not matter) give the first 6 frequencies of the PSHELL of 3 mm to 1e-3 (32 x 24 CQUAD4;
    measured <= 7.6e-4, on a 16 x 12 mesh 3.2e-3 where both are still 2-11 % stiff), with the
    same mass; both within 0.5 % of the Kirchhoff plate (127.39 Hz first)."""
    mat = "MAT1,1,7.e10,,0.33,2700."
    lam = convert_bdf(_deck(tmp_path / "a", _plate(32, 24, f"PCOMP,1\n,1,0.001,0.,,1,0.001,45.\n,1,0.001,-30.\n{mat}")),
                      tmp_path / "a", units="m-N-s")
    ref = convert_bdf(_deck(tmp_path / "b", _plate(32, 24, f"PSHELL,1,1,0.003,1\n{mat}")), tmp_path / "b",
                      units="m-N-s")
    assert lam.mass_kg == pytest.approx(ref.mass_kg, rel=1e-12) == pytest.approx(2700 * 0.003 * A * B)
    f_lam, f_ref = _freqs(lam, 6), _freqs(ref, 6)
    np.testing.assert_allclose(f_lam, f_ref, rtol=1e-3)
    d = 7.0e10 * 0.003**3 / (12 * (1 - 0.33**2))
    kirchhoff = _navier(np.array([[d, 0.33 * d, 0], [0.33 * d, d, 0], [0, 0, 0.67 / 2 * d]]), 2700 * 0.003, 6)
    assert kirchhoff[0] == pytest.approx(127.39, abs=0.01)
    np.testing.assert_allclose(f_lam, kirchhoff, rtol=0.005)


@pytest.mark.slow
@needs_ccx
def test_mat8_pshell_theta_and_mcid_turn_the_material(tmp_path):
    """A single-layer MAT8 PSHELL (2 mm, fibres along x): the first 4 frequencies within 1 % of
    Navier (32 x 24 CQUAD4; 66.31 Hz first). THETA = 90 on every CQUAD4, and MCID = a frame
    whose x axis is the basic y, both give the plate with E1 and E2 exchanged (NU12 -> NU12 E2/E1)
    to 1e-6 (the fibres along y: 100.37 Hz first by Navier)."""
    h = 0.002

    def run(name, theta, mat, extra=""):
        bulk = _plate(32, 24, f"PSHELL,1,8,{h},8\n{mat}\n{extra}", theta)
        return _freqs(convert_bdf(_deck(tmp_path / name, bulk), tmp_path / name, units="m-N-s"), 4)

    f0 = run("x", "", MAT8)
    ref = _navier(_qbar(E1, E2, NU12, G12, 0.0) * h**3 / 12, RHO * h, 4)
    assert ref[0] == pytest.approx(66.31, abs=0.01)
    np.testing.assert_allclose(f0, ref, rtol=0.01)
    f90 = run("t90", "90.", MAT8)
    fmc = run("mcid", "5", MAT8, "CORD2R,5,,0.,0.,0.,0.,0.,1.\n,0.,1.,0.")
    swapped = run("swap", "", f"MAT8,8,{E2},{E1},{NU12 * E2 / E1},{G12},3.5e9,5.e9,{RHO}")
    assert _navier(_qbar(E2, E1, NU12 * E2 / E1, G12, 0.0) * h**3 / 12, RHO * h, 1)[0] == pytest.approx(100.37,
                                                                                                        abs=0.01)
    np.testing.assert_allclose(f90, swapped, rtol=1e-6)
    np.testing.assert_allclose(fmc, swapped, rtol=1e-6)
    assert f90[0] > 1.4 * f0[0]


@pytest.mark.slow
@needs_ccx
def test_sandwich_pcomp_matches_the_sandwich_plate_closed_form(tmp_path):
    """Face / core / face PCOMP: 0.3 mm aluminium MAT1 faces, 6 mm MAT8 honeycomb core (E1 = E2
    = G12 = 1 MPa, G1Z = G2Z = 400 MPa, 50 kg/m^3), 0.4 x 0.3 m simply supported, 32 x 24
    CQUAD4. Oracle: the sandwich plate with thin faces and core shear (Allen; Mindlin without
    rotary inertia), omega^2 = omega_b^2 / (1 + D k^2 / S) with D = E_f t_f d^2 / (2 (1 - nu^2))
    + 2 E_f t_f^3 / (12 (1 - nu^2)), S = G_c d^2 / h_c, d = h_c + t_f, k^2 = (m pi/a)^2 + (n pi/b)^2
    and the mass of faces and core. The first 2 frequencies within 2 % (measured +0.5, +1.7 %;
    421.5 Hz first), the 3rd and 4th within 5 % (+3.2, +4.0 %: the stack carries less core shear
    flexibility than the closed form on short wavelengths), all below the shear-rigid classical
    plate (-1.0 to -1.6 %)."""
    ef, nu, rf, tf, hc, rc, gc = 7.0e10, 0.33, 2700.0, 0.0003, 0.006, 50.0, 4.0e8
    core = f"MAT8,2,1.e6,1.e6,0.,1.e6,{gc},{gc},{rc}"
    lam = convert_bdf(_deck(tmp_path, _plate(32, 24, f"PCOMP,1\n,1,{tf},0.,,2,{hc},0.\n,1,{tf},0.\n"
                                                     f"MAT1,1,{ef},,{nu},{rf}\n{core}")), tmp_path, units="m-N-s")
    mass_area = 2 * rf * tf + rc * hc
    assert lam.mass_kg == pytest.approx(mass_area * A * B, rel=1e-12)
    d = hc + tf
    dd = ef / (1 - nu**2) * (tf * d**2 / 2 + 2 * tf**3 / 12)
    shear = gc * d**2 / hc
    k2 = np.sort([(m * np.pi / A) ** 2 + (n * np.pi / B) ** 2 for m in range(1, 8) for n in range(1, 8)])[:4]
    classical = np.sqrt(dd / mass_area) * k2 / (2 * np.pi)
    allen = classical / np.sqrt(1 + dd * k2 / shear)
    assert allen[0] == pytest.approx(419.5, abs=0.5)
    f = _freqs(lam, 4)
    np.testing.assert_allclose(f[:2], allen[:2], rtol=0.02)
    np.testing.assert_allclose(f, allen, rtol=0.05)
    assert np.all(f < classical)


# --------------------------------------------------------------------------- offsets
def _strip(z: float, prop: str, zoffs: str = "") -> str:
    """Cantilever strip 0.2 x 0.04 m (10 x 2 CQUAD4 at height z), clamped at x = 0; its tip
    grids (two rows, not a hinge line) on an RBE2 to grid 100 at (0.2, 0.02, 0), which carries a 2 kg CONM2 0.03 m above."""
    lines = []
    for j in range(3):
        for i in range(11):
            lines.append(f"GRID,{j * 11 + i + 1},,{0.02 * i},{0.02 * j},{z}")
    for j in range(2):
        for i in range(10):
            n1 = j * 11 + i + 1
            lines.append(f"CQUAD4,{j * 10 + i + 1},1,{n1},{n1 + 1},{n1 + 12},{n1 + 11},,{zoffs}")
    lines.append("GRID,100,,0.2,0.02,0.")
    lines.append("RBE2,200,100,123456,10,11,21,22,32,33")
    lines.append(f"CONM2,300,100,,2.,0.,0.,{0.03}")
    lines.append("SPC1,1,123456,1,12,23")
    return "\n".join(lines) + "\n" + textwrap.dedent(prop).strip()


@needs_ccx
def test_shell_offsets_zoffs_and_pcomp_z0(tmp_path):
    """A 5 mm steel strip whose material lies on the +z side of its GRIDs (CQUAD4 ZOFFS = 2.5 mm
    on a PSHELL; or a PCOMP with Z0 = 0) against the same strip with its GRIDs moved to z = 2.5 mm
    and no offset (the tip mass then 27.5 mm above the mid-surface): the first 2 frequencies (19.93
    and 95.6 Hz, bending with the eccentric mass) to 2e-3, the 3rd and 4th within 4 % (measured
    +2.7 and +3.0 %: CalculiX's rigid offset link stiffens the twist of the strip a little). (A centred PSHELL is no reference here: on lone S4 nodes CalculiX leaves
    the rotations out of the collinear tip RBE2, a hinge with a 0 Hz mode.) Before, ZOFFS was written as CalculiX OFFSET = +ZOFFS/T, which CalculiX ignores on a
    lone shell and reads with the other sign where the node is a knot (measured: the eccentric
    mode ran at 82.8 Hz, with the offset 88.0 Hz); the mirror offset -2.5 mm (78.0 Hz) must differ."""
    mat = "MAT1,1,2.1e11,,0.3,7800."
    ref = convert_bdf(_deck(tmp_path / "ref", _strip(0.0025, f"PSHELL,1,1,0.005,1\n{mat}")), tmp_path / "ref",
                      units="m-N-s")
    zo = convert_bdf(_deck(tmp_path / "zo", _strip(0.0, f"PSHELL,1,1,0.005,1\n{mat}", "0.0025")), tmp_path / "zo",
                     units="m-N-s")
    pc = convert_bdf(_deck(tmp_path / "pc", _strip(0.0, f"PCOMP,1,0.\n,1,0.005,0.\n{mat}")), tmp_path / "pc",
                     units="m-N-s")
    down = convert_bdf(_deck(tmp_path / "dn", _strip(0.0, f"PSHELL,1,1,0.005,1\n{mat}", "-0.0025")),
                       tmp_path / "dn", units="m-N-s")
    nev = 6
    fr, fz, fp, fd = (_freqs(c, nev)[:4] for c in (ref, zo, pc, down))
    np.testing.assert_allclose(fz[:2], fr[:2], rtol=2e-3)  # the two bending modes the eccentric mass couples
    np.testing.assert_allclose(fp[:2], fr[:2], rtol=2e-3)
    np.testing.assert_allclose(fz, fr, rtol=0.04)  # modes 3, 4 (twist, in-plane): +2.7, +3.0 % (measured)
    assert np.max(np.abs(fd[:2] / fr[:2] - 1)) > 0.05


# --------------------------------------------------------------------------- cards and refusals
def test_laminate_layers_sym_merge_split():
    from impmob_uq.io.nastran import pynastran

    shell = pynastran("bdf.cards.properties.shell")
    from impmob_uq.fe.nastran_laminate import Layer, laminate_layers

    sym = shell.PCOMP(1, [8, 8, 9], [0.1, 0.2, 0.3], [0.0, 90.0, 0.0], lam="SYM")
    layers, z0, total = laminate_layers(sym)
    assert total == pytest.approx(1.2) and z0 == pytest.approx(-0.6)
    # 0/90/core/core/90/0: the two core plies (the mirror plane) merged
    assert layers == [Layer(8, 0.1, 0.0), Layer(8, 0.2, 90.0), Layer(9, 0.6, 0.0), Layer(8, 0.2, 90.0),
                      Layer(8, 0.1, 0.0)]
    one, z0, total = laminate_layers(shell.PCOMP(2, [8], [0.4], [30.0], z0=0.0))
    assert one == [Layer(8, 0.2, 30.0), Layer(8, 0.2, 30.0)] and z0 == 0.0  # split: CalculiX then honours offsets


@pytest.mark.parametrize("lam", ["MEM", "BEND", "SMEAR", "SMCORE"])
def test_pcomp_lam_options_refused(tmp_path, lam):
    bulk = f"""
    GRID,1,,0.,0.,0.
    GRID,2,,1.,0.,0.
    GRID,3,,1.,1.,0.
    GRID,4,,0.,1.,0.
    CQUAD4,1,1,1,2,3,4
    PCOMP,1,,,,,,,{lam}
    ,8,0.001,0.,,8,0.001,90.
    {MAT8}
    """
    with pytest.raises(BdfCardError, match=f"LAM = '{lam}'"):
        convert_bdf(_deck(tmp_path, bulk, ""), tmp_path, units="m-N-s")


def test_mat8_pshell_sandwich_and_offset_sandwich_refused(tmp_path):
    base = """
    GRID,1,,0.,0.,0.
    GRID,2,,1.,0.,0.
    GRID,3,,1.,1.,0.
    GRID,4,,0.,1.,0.
    """
    with pytest.raises(BdfCardError, match="MAT8 MID1"):
        convert_bdf(_deck(tmp_path / "a", textwrap.dedent(base) + f"CQUAD4,1,1,1,2,3,4\nPSHELL,1,8,0.01,8,4.\n{MAT8}", ""),
                    tmp_path / "a", units="m-N-s")
    with pytest.raises(BdfCardError, match="ZOFFS"):
        convert_bdf(_deck(tmp_path / "b", textwrap.dedent(base) + "CQUAD4,1,1,1,2,3,4,,0.001\nPSHELL,1,1,0.01,1,4.\n"
                                                 "MAT1,1,7.e10,,0.3,2700.", ""), tmp_path / "b", units="m-N-s")
    with pytest.raises(BdfCardError, match="corner thicknesses"):
        convert_bdf(_deck(tmp_path / "c", textwrap.dedent(base) + f"CQUAD4,1,1,1,2,3,4\n,,,0.1,0.1,0.1,0.1\nPCOMP,1\n,8,0.1,0.\n{MAT8}",
                          ""), tmp_path / "c", units="m-N-s")


@pytest.mark.slow
@needs_ccx
def test_deck_carrier_of_a_laminate_plate_with_a_conm2(tmp_path):
    """The [0/90]s plate (32 x 24) with a 0.5 kg CONM2 at its centre grid, through the deck
    carrier builder at that grid (z): it runs (a MASS on a grid of stacked ply shells failed with
    CalculiX's ``*ERROR in add_bo_st`` until the converter gave it zero-stiffness pattern
    springs), the carrier mass is plate + CONM2 (0.884 kg), kept plus residual effective mass is
    the whole, and the static compliance at the centre is the Navier double series of the
    point-loaded plate, w/F = 4/(ab) sum_{m,n odd} 1/(pi^4 (D11 (m/a)^4 + 2 (D12 + 2 D66)
    (m/a)^2 (n/b)^2 + D22 (n/b)^4)) = 5.685e-5 m/N, within 1 % (measured -0.25 %)."""
    from impmob_uq.fe.user_deck import InterfacePoint, build_deck_carrier

    nx, ny, t = 32, 24, 0.0005
    centre = (ny // 2) * (nx + 1) + nx // 2 + 1
    conv = convert_bdf(_deck(tmp_path, _plate(nx, ny, f"PCOMP,1,,,,,,,SYM\n,8,{t},0.,,8,{t},90.\n{MAT8}\n"
                                                      f"CONM2,77,{centre},,0.5")), tmp_path, units="m-N-s")
    car, rep = build_deck_carrier(conv.inp_path, [InterfacePoint("P", node=centre, dofs=("z",))], 1000.0,
                                  directions=("z",), damping=0.02, damping_model="viscous")
    assert car.mass_kg == pytest.approx(RHO * 4 * t * A * B + 0.5, rel=1e-9)
    assert rep.kept_fraction["z"] + rep.residual_fraction["z"] == pytest.approx(1.0, abs=1e-9)
    z = np.arange(-2, 3) * t
    d = sum(_qbar(E1, E2, NU12, G12, th) * (z[k + 1] ** 3 - z[k] ** 3) / 3 for k, th in enumerate([0, 90, 90, 0]))
    m, n = np.meshgrid(np.arange(1, 400, 2), np.arange(1, 400, 2))
    w = np.sum(4 / (A * B) / (np.pi**4 * (d[0, 0] * (m / A) ** 4 + 2 * (d[0, 1] + 2 * d[2, 2]) * (m / A) ** 2
                                          * (n / B) ** 2 + d[1, 1] * (n / B) ** 4)))
    assert w == pytest.approx(5.685e-5, rel=1e-3)
    assert car.static_compliance[0, 0] == pytest.approx(w, rel=0.01)


@pytest.mark.slow
@needs_ccx
def test_tilted_laminate_plate_is_the_flat_one(tmp_path):
    """The [0/90]s plate on 16 x 12 CQUAD4 in the basic x-y plane, and the same plate with its
    GRIDs given in a CORD2R frame turned 30 degrees about x and 40 degrees about the new z (CP and
    CD in that frame, the SPCs in it): the same 6 frequencies to 1e-5 (the ply axes follow the
    element edges and normals, not the basic axes). With CTRIA3 (each quad split in two) the
    stack is S3 with the same mass; CalculiX's S3 locks in bending (measured here 3.4x the quads'
    first frequency, and 3.6x for a plain PSHELL on the same triangles: the converter's CTRIA3 ->
    S3 of every shell, not of laminates only), so only that it runs is checked."""
    t = 0.0005
    prop = f"PCOMP,1,,,,,,,SYM\n,8,{t},0.,,8,{t},90.\n{MAT8}"
    flat = convert_bdf(_deck(tmp_path / "flat", _plate(16, 12, prop)), tmp_path / "flat", units="m-N-s")
    c30, s30, c40, s40 = np.cos(np.radians(30)), np.sin(np.radians(30)), np.cos(np.radians(40)), np.sin(np.radians(40))
    rx = np.array([[1, 0, 0], [0, c30, -s30], [0, s30, c30]])
    rz = np.array([[c40, -s40, 0], [s40, c40, 0], [0, 0, 1]])
    rot = rx @ rz  # columns: the frame's axes in basic
    origin = np.array([0.1, -0.2, 0.3])
    zpt, xpt = origin + rot[:, 2], origin + rot[:, 0]
    frame = ("CORD2R,9,," + ",".join(f"{v:.15g}" for v in np.hstack([origin, zpt])) + "\n,"
             + ",".join(f"{v:.15g}" for v in xpt))
    lines = []
    for line in _plate(16, 12, prop).splitlines():
        if line.startswith("GRID"):
            f = line.split(",")
            line = f"GRID,{f[1]},9,{f[3]},{f[4]},{f[5]},9"
        lines.append(line)
    tilted_bulk = "\n".join(lines) + "\n" + frame
    tilted = convert_bdf(_deck(tmp_path / "tilt", tilted_bulk), tmp_path / "tilt", units="m-N-s")
    assert tilted.mass_kg == pytest.approx(flat.mass_kg, rel=1e-12)
    f_flat, f_tilt = _freqs(flat, 6), _freqs(tilted, 6)
    np.testing.assert_allclose(f_tilt, f_flat, rtol=1e-5)
    tri_lines = []
    for line in _plate(16, 12, prop).splitlines():
        if line.startswith("CQUAD4"):
            f = line.split(",")
            e, g = int(f[1]), f[3:7]
            line = f"CTRIA3,{2 * e - 1},1,{g[0]},{g[1]},{g[2]}\nCTRIA3,{2 * e},1,{g[0]},{g[2]},{g[3]}"
        tri_lines.append(line)
    tri = convert_bdf(_deck(tmp_path / "tri", "\n".join(tri_lines)), tmp_path / "tri", units="m-N-s")
    assert tri.element_counts == {"S3": 3 * 2 * 16 * 12}
    assert tri.mass_kg == pytest.approx(flat.mass_kg, rel=1e-12)
    assert np.all(_freqs(tri, 2) > f_flat[:2])  # it runs; S3 is far too stiff (see the docstring)


def test_ply_materials_from_mat8_and_mat1(tmp_path):
    """MAT8 -> E1, E2, E3 = E2, NU12, nu13 = nu23 = 0, G12, G13 = G1Z, G23 = G2Z (pyNastran reads a
    blank G1Z/G2Z as 1e8: then G12); MAT1 -> E, E, E, nu, 0, 0, G, G, G with G = E / (2 (1 + nu));
    in mm-N-t the moduli scale by 1e6 (MPa -> Pa) and the density by 1e12 (t/mm^3 -> kg/m^3)."""
    from impmob_uq.fe.nastran_bdf import read_bdf, unit_system
    from impmob_uq.fe.nastran_laminate import ply_material

    p = _deck(tmp_path, "MAT8,8,1.4e5,1.e4,0.3,5.e3,,,1.6-9\nMAT8,9,1.,1.,0.,1.,400.,200.,5.-11\n"
                        "MAT1,1,7.e4,,0.33,2.7-9", "")
    m = read_bdf(p)
    us = unit_system("mm-N-t")
    ply = ply_material(m.materials[8], us.stress_pa, us.density_kg_m3)
    assert (ply.e1, ply.e2, ply.e3, ply.nu12, ply.nu13, ply.nu23) == pytest.approx((1.4e11, 1e10, 1e10, 0.3, 0, 0))
    assert (ply.g12, ply.g13, ply.g23, ply.rho) == pytest.approx((5e9, 5e9, 5e9, 1600.0))
    core = ply_material(m.materials[9], us.stress_pa, us.density_kg_m3)
    assert (core.g13, core.g23, core.rho) == pytest.approx((4e8, 2e8, 50.0))
    iso = ply_material(m.materials[1], us.stress_pa, us.density_kg_m3)
    assert (iso.e1, iso.e3, iso.nu12, iso.nu23, iso.g23) == pytest.approx((7e10, 7e10, 0.33, 0.0, 7e10 / 2.66))
