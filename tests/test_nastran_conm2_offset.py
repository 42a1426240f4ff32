"""CONM2 with offset and inertia on a plain shell or beam GRID (no RBE2/RBE3), issue 14.

The converter hangs the CONM2's six-point cluster on a ``*RIGID BODY`` over the ends of two stiff
massless B32R arms through the grid (the knot of the arms with the grid's elements carries the
grid's rotations). Oracles, all independent of the converter:

* a clamped cantilever (20 CBARs) with a tip CONM2 offset along the axis and with rotary inertia:
  a directly assembled Euler-Bernoulli beam (200 Hermite elements, consistent mass) with the rigid
  mass at the tip, ``M_tip += m [[1, e], [e, e^2]] + J [[0, 0], [0, 1]]`` per bending plane;
* a clamped plate (CQUAD4) with a CONM2 50 mm above a grid: the same deck with the mass on an RBE2
  spider (the grid and its four neighbours to a grid at the CG);
* the mass properties: the MASS elements of the converted deck have the CONM2's mass, CG and
  inertia tensor, and a static gravity load in CalculiX puts the CG where the CONM2 says;
* two arm stiffnesses (1e2 and 1e3 x the deck's modulus) give the same modes to 1e-4 (converged,
  not ill-conditioned; at 1e4 the first cantilever mode moved by 2e-4, the onset of round-off).
"""

from __future__ import annotations

import re
import shutil
import textwrap
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg

pytest.importorskip("pyNastran")

from impmob_uq.fe.calculix import parse_dat, run_ccx
from impmob_uq.fe.nastran_bdf import BdfCardError, _Converter, convert_bdf

needs_ccx = pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx not installed")

E_STEEL, RHO_STEEL = 2.1e11, 7800.0
AREA = 0.02 * 0.01  # PBARL BAR 20 x 10 mm
I_Y, I_Z = 0.02 * 0.01**3 / 12, 0.01 * 0.02**3 / 12  # bending along y (small) and along z


def _deck(folder: Path, bulk: str, case: str = "SPC = 1\n") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "t.bdf"
    p.write_text("SOL 103\nCEND\n" + case + "BEGIN BULK\n" + textwrap.dedent(bulk).strip() + "\nENDDATA\n")
    return p


def _modes(conv, nev: int) -> np.ndarray:
    deck = conv.inp_path.read_text() + f"*STEP\n*FREQUENCY\n{nev}\n*END STEP\n"
    return parse_dat(run_ccx(deck, timeout_s=300).dat).frequency_hz[0]


def _cantilever(conm2: str, spc: str = "SPC1,1,123456,1") -> str:
    grids = "\n".join(f"GRID,{i + 1},,{i * 0.05},0.,0." for i in range(21))
    bars = "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0." for i in range(20))
    return (f"{grids}\n{bars}\nMAT1,1,{E_STEEL},,0.3,{RHO_STEEL}\n{spc}\nPBARL,1,1,,BAR\n,0.02,0.01\n"
            + textwrap.dedent(conm2))


def _euler_bernoulli(ei, mu, length, m, e, j, n=200, k=3, k_rot=0.0):
    """Lowest k frequencies [Hz] of the assembled clamped Euler-Bernoulli beam (n Hermite elements,
    consistent mass) with a rigid mass m at distance e beyond the tip along the axis, of rotary
    inertia j about its centre, and a grounded rotational spring k_rot at the tip (bending plane of
    ei)."""
    h = length / n
    ke = ei / h**3 * np.array([[12, 6 * h, -12, 6 * h], [6 * h, 4 * h * h, -6 * h, 2 * h * h],
                               [-12, -6 * h, 12, -6 * h], [6 * h, 2 * h * h, -6 * h, 4 * h * h]])
    me = mu * h / 420 * np.array([[156, 22 * h, 54, -13 * h], [22 * h, 4 * h * h, 13 * h, -3 * h * h],
                                  [54, 13 * h, 156, -22 * h], [-13 * h, -3 * h * h, -22 * h, 4 * h * h]])
    nd = 2 * (n + 1)
    kk, mm = np.zeros((nd, nd)), np.zeros((nd, nd))
    for i in range(n):
        s = slice(2 * i, 2 * i + 4)
        kk[s, s] += ke
        mm[s, s] += me
    mm[-2:, -2:] += m * np.array([[1.0, e], [e, e * e]]) + j * np.array([[0.0, 0.0], [0.0, 1.0]])
    kk[-1, -1] += k_rot
    lam = scipy.linalg.eigh(kk[2:, 2:], mm[2:, 2:], eigvals_only=True)
    return np.sqrt(lam[:k]) / (2 * np.pi)


def _oracle(m, e, j):
    """Both bending planes of the cantilever, sorted (torsion and axial modes lie far above)."""
    mu = RHO_STEEL * AREA
    return np.sort(np.r_[_euler_bernoulli(E_STEEL * I_Y, mu, 1.0, m, e, j),
                         _euler_bernoulli(E_STEEL * I_Z, mu, 1.0, m, e, j)])


@needs_ccx
def test_cantilever_tip_conm2_offset_and_inertia_is_euler_bernoulli(tmp_path, monkeypatch):
    """1 kg CONM2 at the tip grid, offset e = 0.1 m along the axis, inertia I22 = I33 = 0.01 kg m^2
    (I11 = 1e-4 keeps torsion near 300 Hz): the four lowest frequencies (two per bending plane) are
    the assembled Euler-Bernoulli beam's (3.937, 7.875, 30.07, 60.15 Hz) within 1 %; the B32R beam
    itself runs +0.45 % over Euler-Bernoulli (the same deck with a plain 1 kg tip mass), so the ratio
    offset / plain is checked to 0.1 % (measured 0.04 %). The offset and inertia move the second
    bending mode -24 %: a converter that dropped them fails. Arms 1e2 or 1e3 x the modulus: the same
    six modes to 1e-4 (measured 2e-5)."""
    conm2 = "CONM2,100,21,,1.,0.1,0.,0.,,+C\n+C,1.e-4,,0.01,,,0.01\n"
    conv = convert_bdf(_deck(tmp_path / "off", _cantilever(conm2)), tmp_path / "off", units="m-N-s")
    assert conv.element_counts["MASS"] == 6 and conv.element_counts["B32R"] == 24  # 20 bars + 2 arms of 2 halves
    assert any("knot" in n for n in conv.notes)
    f_off = _modes(conv, 6)
    plain = convert_bdf(_deck(tmp_path / "plain", _cantilever("CONM2,100,21,,1.\n")), tmp_path / "plain",
                        units="m-N-s")
    f_plain = _modes(plain, 4)
    ora_off, ora_plain = _oracle(1.0, 0.1, 0.01)[:4], _oracle(1.0, 0.0, 0.0)[:4]
    np.testing.assert_allclose(f_off[:4], ora_off, rtol=0.01)
    np.testing.assert_allclose(f_off[:4] / f_plain, ora_off / ora_plain, rtol=1e-3)
    assert f_off[2] < 0.8 * f_plain[2]
    monkeypatch.setattr(_Converter, "arm_modulus_factor", 1e2)
    soft = convert_bdf(_deck(tmp_path / "soft", _cantilever(conm2)), tmp_path / "soft", units="m-N-s")
    np.testing.assert_allclose(_modes(soft, 6), f_off, rtol=1e-4)


@needs_ccx
@pytest.mark.parametrize("axis, v, inertia", [(1, "0.,0.,1.", "0.01,,1.e-4,,,0.01"), (2, "0.,1.,0.", "0.01,,0.01,,,1.e-4")])
def test_cantilever_along_y_and_z_with_tip_conm2(tmp_path, axis, v, inertia):
    """The same cantilever and CONM2 along basic y and z (the CONM2's arms are along y and z, so one
    of them lies along the bar): the same assembled Euler-Bernoulli frequencies within 1 % (measured
    +0.2 .. +0.5 %, as along x)."""
    def at(i):
        return ",".join(str(i * 0.05 if k == axis else 0.0) for k in range(3))

    grids = "\n".join(f"GRID,{i + 1},,{at(i)}" for i in range(21))
    bars = "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},{v}" for i in range(20))
    off = ",".join("0.1" if k == axis else "0." for k in range(3))
    text = (f"{grids}\n{bars}\nMAT1,1,{E_STEEL},,0.3,{RHO_STEEL}\nSPC1,1,123456,1\nPBARL,1,1,,BAR\n,0.02,0.01\n"
            f"CONM2,100,21,,1.,{off},,+C\n+C,{inertia}\n")
    conv = convert_bdf(_deck(tmp_path, text), tmp_path, units="m-N-s")
    np.testing.assert_allclose(_modes(conv, 4), _oracle(1.0, 0.1, 0.01)[:4], rtol=0.01)


@needs_ccx
def test_tip_conm2_with_a_rotational_spring_on_the_same_grid(tmp_path):
    """The same tip CONM2 and a grounded CELAS2 of 50 N m/rad on the tip rotation about z (DOF 6;
    the spring's arm is one of the CONM2's arms): the bending modes along y stiffen by the assembled
    beam's ratios (1.0526, 1.0128; measured 1.0525, 1.0126), those along z do not move."""
    base = "CONM2,100,21,,1.,0.1,0.,0.,,+C\n+C,1.e-4,,0.01,,,0.01\n"
    f0 = _modes(convert_bdf(_deck(tmp_path / "a", _cantilever(base)), tmp_path / "a", units="m-N-s"), 4)
    f1 = _modes(convert_bdf(_deck(tmp_path / "b", _cantilever(base + "CELAS2,300,50.,21,6\n")), tmp_path / "b",
                            units="m-N-s"), 4)
    mu = RHO_STEEL * AREA
    ratio = (_euler_bernoulli(E_STEEL * I_Y, mu, 1.0, 1.0, 0.1, 0.01, k_rot=50.0)
             / _euler_bernoulli(E_STEEL * I_Y, mu, 1.0, 1.0, 0.1, 0.01))
    np.testing.assert_allclose(f1[[0, 2]] / f0[[0, 2]], ratio[:2], rtol=5e-4)
    np.testing.assert_allclose(f1[[1, 3]], f0[[1, 3]], rtol=1e-5)


NX, NY, H = 8, 6, 50.0  # mm


def _gid(i, j):
    return 1 + i + (NX + 1) * j


def _plate(extra: str) -> str:
    """400 x 300 x 2 mm aluminium CQUAD4 plate (mm-N-t), the edge x = 0 clamped."""
    g = [f"GRID,{_gid(i, j)},,{i * H},{j * H},0." for j in range(NY + 1) for i in range(NX + 1)]
    q = [f"CQUAD4,{1000 + i + NX * j},1,{_gid(i, j)},{_gid(i + 1, j)},{_gid(i + 1, j + 1)},{_gid(i, j + 1)}"
         for j in range(NY) for i in range(NX)]
    spc = [f"SPC1,1,123456,{_gid(0, j)}" for j in range(NY + 1)]
    return "\n".join(g + q + spc + ["PSHELL,1,1,2.,1", "MAT1,1,70000.,,0.3,2.7e-9", extra])


@needs_ccx
def test_plate_conm2_above_a_shell_grid_against_an_rbe2_spider(tmp_path, monkeypatch):
    """0.5 kg CONM2 50 mm above grid (300, 150) of the clamped plate. Against the same deck with
    an RBE2 (the grid and its four neighbours, CM 123456) to a grid at the CG holding the mass:
    the two plate modes agree within 1.5 % (measured -0.6 %, -1.0 %: the spider also stiffens the
    100 mm patch under it, the single grid does not); the offset lowers the second mode 19 % below
    the point mass on the grid, so the test sees it. The rocking mode of the mass (in-plane, on the
    plate's rotational stiffness) is not compared: at one grid it is 49.0 Hz, on the five-grid
    spider 58.5 Hz (a moment on one shell node meets the plate's local, mesh-dependent
    rotational stiffness; Nastran's CONM2 on the grid has the same dependence). What Nastran's
    CONM2 offset means, a rigid post from the grid to the mass, is checked on all six modes,
    rocking included: a massless CBAR post (10 x 10 mm, E = 1e4 x the plate's) from the grid to a
    grid at the CG holding the point mass (the bar converter, not this one) gives the same
    frequencies to 1e-4 (measured 1e-5). Mass: 0.648 kg of plate + 0.5 kg. Arms 1e2 or 1e3 x the
    modulus: the same four modes to 1e-4."""
    c = _gid(6, 3)
    off = f"CONM2,500,{c},,5.e-4,0.,0.,50."
    conv = convert_bdf(_deck(tmp_path / "off", _plate(off)), tmp_path / "off", units="mm-N-t")
    assert conv.mass_kg == pytest.approx(0.4 * 0.3 * 0.002 * 2700 + 0.5, rel=1e-9)
    f_off = _modes(conv, 6)
    spider = (f"GRID,900,,300.,150.,50.\nRBE2,800,900,123456,{c},{c - 1},{c + 1},{c - NX - 1},{c + NX + 1}\n"
              "CONM2,500,900,,5.e-4")
    f_rbe2 = _modes(convert_bdf(_deck(tmp_path / "rbe2", _plate(spider)), tmp_path / "rbe2", units="mm-N-t"), 4)
    f_point = _modes(convert_bdf(_deck(tmp_path / "pt", _plate(f"CONM2,500,{c},,5.e-4")), tmp_path / "pt",
                                 units="mm-N-t"), 4)
    np.testing.assert_allclose(f_off[:2], f_rbe2[:2], rtol=0.015)
    post = (f"GRID,900,,300.,150.,50.\nCBAR,700,7,{c},900,1.,0.,0.\nPBARL,7,2,,BAR\n,10.,10.\n"
            "MAT1,2,7.e8,,0.3,0.\nCONM2,500,900,,5.e-4")
    f_post = _modes(convert_bdf(_deck(tmp_path / "post", _plate(post)), tmp_path / "post", units="mm-N-t"), 6)
    np.testing.assert_allclose(f_off, f_post, rtol=1e-4)
    assert f_off[1] < 0.85 * f_point[1]
    monkeypatch.setattr(_Converter, "arm_modulus_factor", 1e2)
    soft = convert_bdf(_deck(tmp_path / "soft", _plate(off)), tmp_path / "soft", units="mm-N-t")
    np.testing.assert_allclose(_modes(soft, 4), f_off[:4], rtol=1e-4)


@needs_ccx
def test_deck_carrier_of_the_converted_plate_has_the_conm2_mass_and_cg(tmp_path):
    """The deck carrier builder on the converted plate with the CONM2 50 mm above grid (300, 150):
    its rigid-body mass (EMAS plus the MASS elements) is 0.648 + 0.5 kg with the CG at
    ((0.648 0.2 + 0.5 0.3) / 1.148, 0.15, 0.5 0.05 / 1.148) m; the kept modes' effective-mass
    fractions up to 300 Hz equal those of the stiff-post deck (previous test) to 1e-4 (measured
    1e-6) and the modal sums match the static gravity solve (z: 0.99994)."""
    from impmob_uq.fe.user_deck import InterfacePoint, build_deck_carrier

    c = _gid(6, 3)
    post = (f"GRID,900,,300.,150.,50.\nCBAR,700,7,{c},900,1.,0.,0.\nPBARL,7,2,,BAR\n,10.,10.\n"
            "MAT1,2,7.e8,,0.3,0.\nCONM2,500,900,,5.e-4")
    reps = {}
    for name, extra in (("off", f"CONM2,500,{c},,5.e-4,0.,0.,50."), ("post", post)):
        conv = convert_bdf(_deck(tmp_path / name, _plate(extra)), tmp_path / name, units="mm-N-t")
        _, reps[name] = build_deck_carrier(conv.inp_path, [InterfacePoint("P", node=_gid(8, 6), dofs=("x", "y", "z"))],
                                           300.0, damping=0.02, damping_model="viscous")
    rep = reps["off"]
    assert rep.mass_kg == pytest.approx(1.148, rel=1e-9)
    np.testing.assert_allclose(rep.centre_of_gravity_m, [(0.648 * 0.2 + 0.5 * 0.3) / 1.148, 0.15, 0.025 / 1.148],
                               atol=1e-9)
    for d in "xyz":
        assert rep.kept_fraction[d] == pytest.approx(reps["post"].kept_fraction[d], rel=1e-4)
    assert rep.gravity_modal_ratio["z"] == pytest.approx(1.0, abs=1e-3)


def _mass_elements(inp: str, first_aux: int):
    """(positions (n, 3), masses (n,)) of the MASS elements of a converted deck on helper nodes."""
    nodes = {}
    for m in re.finditer(r"^(\d+), ([-\d.e+]+), ([-\d.e+]+), ([-\d.e+]+)$", inp, re.MULTILINE):
        nodes[int(m.group(1))] = [float(m.group(k)) for k in (2, 3, 4)]
    pos, mass = [], []
    for m in re.finditer(r"\*ELEMENT, TYPE=MASS, ELSET=\w+\n\d+, (\d+)\n\*MASS, ELSET=\w+\n(\S+)", inp):
        n = int(m.group(1))
        if n >= first_aux:
            pos.append(nodes[n])
            mass.append(float(m.group(2)))
    return np.array(pos), np.array(mass)


@needs_ccx
def test_mass_and_centre_of_gravity_of_the_converted_conm2(tmp_path):
    """CONM2 2 kg at (0.1, 0.03, 0.04) m from the tip grid of the cantilever with a full inertia
    tensor: the MASS elements of the converted deck sum to 2 kg with the CG at the tip + offset and
    the inertia tensor about it (to 1e-9). In CalculiX, the beam held at grid 1 (1234) and grid 2
    (23) under a unit gravity along x: the support at x = 0.05 m carries the CONM2's moments,
    R2y = m y_cg / 0.05 = 1.2 N and R2z = m z_cg / 0.05 = 1.6 N (the bar's own mass is on the axis)
    to 1e-4: the masses move with the grid (the rigid body and the arms carry them)."""
    conm2 = "CONM2,100,21,,2.,0.1,0.03,0.04,,+C\n+C,0.02,0.001,0.015,-0.002,0.003,0.01\n"
    conv = convert_bdf(_deck(tmp_path, _cantilever(conm2, "SPC1,1,1234,1\nSPC1,1,23,2")), tmp_path, units="m-N-s")
    _, _, m, cg, inertia = conv.conm2[0]
    assert m == 2.0
    np.testing.assert_allclose(cg, [1.1, 0.03, 0.04], atol=1e-12)
    inp = conv.inp_path.read_text()
    pos, mass = _mass_elements(inp, conv.first_aux_node)
    assert mass.sum() == pytest.approx(2.0, rel=1e-12) and len(mass) == 6
    np.testing.assert_allclose(mass @ pos / mass.sum(), cg, atol=1e-9)
    d = pos - cg
    about_cg = sum(mk * (dk @ dk * np.eye(3) - np.outer(dk, dk)) for mk, dk in zip(mass, d))
    np.testing.assert_allclose(about_cg, inertia, atol=1e-9)
    np.testing.assert_allclose(inertia, [[0.02, -0.001, 0.002], [-0.001, 0.015, -0.003], [0.002, -0.003, 0.01]])
    sets = ["ESTRUCT"] + re.findall(r"TYPE=MASS, ELSET=(\w+)", inp)
    deck = (inp + "*NSET, NSET=NSUP\n2\n*STEP\n*STATIC\n*DLOAD\n" + "".join(f"{s}, GRAV, 1., 1., 0., 0.\n" for s in sets)
            + "*NODE PRINT, NSET=NSUP\nRF\n*END STEP\n")
    dat = run_ccx(deck, timeout_s=120).dat
    row = re.search(r"forces \(fx,fy,fz\) for set NSUP.*\n\s*\n\s*2\s+(\S+)\s+(\S+)\s+(\S+)", dat)
    r2 = np.array([float(row.group(k)) for k in (2, 3)])
    np.testing.assert_allclose(r2, [2.0 * 0.03 / 0.05, 2.0 * 0.04 / 0.05], rtol=1e-4)


def test_conm2_offset_on_a_grid_without_rotations_is_refused(tmp_path):
    """A CONM2 with offset on a grid of rods only (no rotations in CalculiX) stays refused, naming
    the way out: an RBE2/RBE3, or the CONM2 as a unit (conm2 = "units")."""
    bulk = """
    GRID,1,,0.,0.,0.
    GRID,2,,1.,0.,0.
    CROD,10,1,1,2
    PROD,1,1,1.e-4
    MAT1,1,2.1e11,,0.3,7800.
    CONM2,2,2,,3.,0.,0.,0.1
    """
    with pytest.raises(BdfCardError, match=r'CONM2 2: offset .* no rotations .*conm2 = "units"'):
        convert_bdf(_deck(tmp_path, bulk, case=""), tmp_path, units="m-N-s")
