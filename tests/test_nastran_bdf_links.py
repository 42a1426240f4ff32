"""CBAR/CBEAM offsets and pin flags, rotational CELAS/CBUSH through the Nastran -> CalculiX
converter (impmob_uq.fe.nastran_bdf).

Oracles (none from the converter): Euler-Bernoulli cantilever, clamped-clamped and
clamped-pinned beams; the parallel-axis theorem for two offset bars on one line of grids; the
torsional spring-mass sqrt(k/J).
"""

from __future__ import annotations

import shutil
import textwrap

import numpy as np
import pytest

pytest.importorskip("pyNastran")

from test_nastran_laminate import _deck, _freqs  # the same deck and ccx helpers

from impmob_uq.errors import InputError
from impmob_uq.fe.calculix import parse_dat, run_ccx
from impmob_uq.fe.nastran_bdf import BdfCardError, convert_bdf

needs_ccx = pytest.mark.skipif(shutil.which("ccx") is None, reason="CalculiX ccx not installed")

E, RHO, SIDE = 2.1e11, 7800.0, 0.01  # steel, square 10 mm bars
I_BAR, A_BAR = SIDE**4 / 12, SIDE**2
N_BARS = 40  # along x, 1 m




def _beam(bars: str, spc: str) -> str:
    grids = "\n".join(f"GRID,{i + 1},,{i / N_BARS},0.,0." for i in range(N_BARS + 1))
    return f"{grids}\n{bars}\nPBARL,1,1,,BAR\n,{SIDE},{SIDE}\nMAT1,1,{E},,0.3,{RHO}\nSPC1,1,123456,{spc}"


def _eb(beta_l: float) -> float:
    """Euler-Bernoulli frequency (beta L)^2 / (2 pi) sqrt(E I / (rho A L^4)) of the 1 m bar [Hz]."""
    return beta_l**2 / (2 * np.pi) * np.sqrt(E * I_BAR / (RHO * A_BAR))


# --------------------------------------------------------------------------- offsets
@needs_ccx
def test_offset_cantilever_and_two_offset_bars_parallel_axis(tmp_path):
    """(a) A cantilever of 40 CBARs whose ends are offset WA = WB = (0, 0, 10 mm) from grids on
    the x axis, clamped at grid 1: the Euler-Bernoulli cantilever, 8.382 Hz in both planes, to
    0.5 % (measured 8.381; the rigid link clamps the offset root). (b) Two such bars on the same
    grids, offset +10 and -10 mm: bending in the x-z plane is the parallel-axis section
    2 (I + A e^2) with mass 2 rho A, 30.22 Hz, to 1 % (measured -0.26 %: the bars are tied only
    at the grids, a Vierendeel girder slightly softer in shear); bending in the x-y plane stays
    8.382 Hz (0.5 %). The mass is the bars' (links massless)."""
    one = "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0.\n,,,0.,0.,0.01,0.,0.,0.01" for i in range(N_BARS))
    conv = convert_bdf(_deck(tmp_path / "a", _beam(one, "1")), tmp_path / "a", units="m-N-s")
    assert conv.element_counts == {"B32R": 3 * N_BARS}  # each bar and its two links
    assert conv.mass_kg == pytest.approx(RHO * A_BAR * 1.0, rel=1e-9)
    assert any("WA/WB" in n for n in conv.notes)
    f = _freqs(conv, 4)
    np.testing.assert_allclose(f[:2], _eb(1.8751), rtol=0.005)
    two = one + "\n" + "\n".join(f"CBAR,{i + 101},1,{i + 1},{i + 2},0.,1.,0.\n,,,0.,0.,-0.01,0.,0.,-0.01"
                                 for i in range(N_BARS))
    conv2 = convert_bdf(_deck(tmp_path / "b", _beam(two, "1")), tmp_path / "b", units="m-N-s")
    assert conv2.mass_kg == pytest.approx(2 * RHO * A_BAR, rel=1e-9)
    f2 = _freqs(conv2, 4)
    i_two = 2 * (I_BAR + A_BAR * 0.01**2)
    parallel = 1.8751**2 / (2 * np.pi) * np.sqrt(E * i_two / (RHO * 2 * A_BAR))
    assert parallel == pytest.approx(30.22, abs=0.01)
    assert f2[0] == pytest.approx(_eb(1.8751), rel=0.005)
    assert f2[1] == pytest.approx(parallel, rel=0.01)


# --------------------------------------------------------------------------- pin flags
@needs_ccx
def test_pin_flags_release_the_rotations(tmp_path):
    """40 CBARs between grids clamped at both ends (123456). With PA = 456 on the first bar its
    end at grid 1 is a hinge: the clamped-pinned beam, (beta L)^2 = 15.418, 36.76 Hz, to 0.5 %
    (measured +0.16 %), in both planes; without pin flags the clamped-clamped 53.34 Hz (22.373)
    to 0.5 %. (Before, every pin flag was refused.)"""
    def bars(pa):
        return "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0.\n,{pa if i == 0 else ''}" for i in range(N_BARS))

    pinned = convert_bdf(_deck(tmp_path / "p", _beam(bars("456"), f"1,{N_BARS + 1}")), tmp_path / "p",
                         units="m-N-s")
    clamped = convert_bdf(_deck(tmp_path / "c", _beam(bars(""), f"1,{N_BARS + 1}")), tmp_path / "c",
                          units="m-N-s")
    assert any("pin flags" in n for n in pinned.notes)
    fp, fc = _freqs(pinned, 4), _freqs(clamped, 4)
    assert _eb(15.418**0.5) == pytest.approx(36.76, abs=0.01)
    np.testing.assert_allclose(fp[:2], _eb(15.418**0.5), rtol=0.005)
    np.testing.assert_allclose(fc[:2], _eb(22.373**0.5), rtol=0.005)


@needs_ccx
def test_partial_pin_flags(tmp_path):
    """The clamped-clamped 40-bar beam with pin flags on its first bar at grid 1. PA = 5 releases
    the rotation about the element y axis (v = basic y): the first mode is the clamped-pinned one
    (36.76 Hz) deflecting along z, the second the clamped-clamped one (53.34 Hz) along y; PA = 6
    the other way round (0.5 %). Torsion: with PA = 456 the shaft is held at grid 41 only, with
    PA = 56 at both ends, so its first torsion frequency (the first mode with no translation of
    the axis) doubles: ratio 2 to 1e-3 (measured 1609.0 / 804.5 Hz). The kept rotations are tied
    through stiff arms (CalculiX leaves MPCs on beam rotations out)."""
    def run(pa):
        bars = "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0.\n,{pa if i == 0 else ''}" for i in range(N_BARS))
        conv = convert_bdf(_deck(tmp_path / pa, _beam(bars, f"1,{N_BARS + 1}")), tmp_path / pa, units="m-N-s")
        deck = conv.inp_path.read_text() + "*STEP\n*FREQUENCY\n20\n*NODE PRINT, NSET=NGRID\nU\n*END STEP\n"
        d = parse_dat(run_ccx(deck, timeout_s=300).dat)
        f, shapes = np.asarray(d.frequency_hz[0]), d.mode_displacements[0]
        peak = [np.max([np.abs(np.asarray(shapes[k + 1][g])) for g in shapes[k + 1]], axis=0) for k in range(len(f))]
        return f, peak

    pinned, clamped = _eb(15.418**0.5), _eb(22.373**0.5)
    for pa, first_axis in (("5", 2), ("6", 1)):
        f, peak = run(pa)
        np.testing.assert_allclose(f[:2], [pinned, clamped], rtol=0.005)
        assert int(np.argmax(peak[0])) == first_axis and int(np.argmax(peak[1])) == 3 - first_axis

    def torsion(pa):
        f, peak = run(pa)
        size = max(p.max() for p in peak)
        return next(f[k] for k in range(len(f)) if peak[k].max() < 1e-3 * size)

    assert torsion("56") / torsion("456") == pytest.approx(2.0, rel=1e-3)


# --------------------------------------------------------------------------- rotational springs
def _ballast(n: int = 10) -> str:
    """Grids with 1 kg on grounded 1e12 N/m springs (modes near 160 kHz): ARPACK needs more DOFs
    than a tiny spring-mass deck has."""
    lines = []
    for i in range(n):
        g = 9001 + i
        lines.append(f"GRID,{g},,{10.0 + i},10.,10.")
        lines.append(f"CONM2,{g},{g},,1.")
        lines += [f"CELAS2,{g * 10 + c},1.e12,{g},{c}" for c in (1, 2, 3)]
    return "\n".join(lines)


@needs_ccx
def test_rotational_celas_and_cbush_on_an_rbe2_grid(tmp_path):
    """A rigid body (RBE2 from grid 1 to grid 2) carrying a CONM2 with inertia J_xx = 0.5,
    J_yy = 0.8 kg m^2 at grid 1, translations and the z rotation held: a CELAS1 on component 4
    (k = 2000 N m/rad) and a grounded CBUSH with K5 = 5000 N m/rad give the torsional
    spring-mass frequencies sqrt(k/J)/(2 pi) = 10.066 and 12.582 Hz, to 1e-4 (measured to 7
    digits on the rigid body's rotation node)."""
    bulk = """
    GRID,1,,0.,0.,0.
    GRID,2,,0.,0.1,0.
    RBE2,10,1,123456,2
    CONM2,20,1,,3.,,,,,+C
    +C,0.5,,0.8,,,0.3
    CELAS1,30,31,1,4
    PELAS,31,2000.
    CBUSH,40,41,1,,,,,0
    PBUSH,41,K,0.,0.,0.,0.,5000.,0.
    SPC1,1,1236,1
    """
    conv = convert_bdf(_deck(tmp_path, textwrap.dedent(bulk) + _ballast()), tmp_path, units="m-N-s")
    assert any("rotational CELAS/CBUSH" in n for n in conv.notes)
    f = _freqs(conv, 2)
    np.testing.assert_allclose(f, [np.sqrt(2000 / 0.5) / (2 * np.pi), np.sqrt(5000 / 0.8) / (2 * np.pi)], rtol=1e-4)
    assert f[0] == pytest.approx(10.066, abs=1e-3)


def test_rotational_spring_on_a_grid_without_rotations_refused(tmp_path):
    """A grid of no shell, beam or RBE2 has no rotation in CalculiX: a rotational spring there is
    refused, naming the grid; a spring coupling a rotation with a translation too."""
    bulk = _beam("CBAR,1,1,1,2,0.,1.,0.\nGRID,99,,5.,5.,5.\nCONM2,98,99,,1.\nCELAS1,30,31,99,4\nPELAS,31,2000.", "1")
    with pytest.raises(BdfCardError, match="GRID 99, which has no rotation"):
        convert_bdf(_deck(tmp_path / "a", bulk), tmp_path / "a", units="m-N-s")
    mixed = _beam("CBAR,1,1,1,2,0.,1.,0.\nCELAS1,30,31,2,4,3,1\nPELAS,31,2000.", "1")
    with pytest.raises(BdfCardError, match="couple a rotation with a translation"):
        convert_bdf(_deck(tmp_path / "b", mixed), tmp_path / "b", units="m-N-s")


@needs_ccx
def test_rotational_spring_at_a_beam_tip(tmp_path):
    """The 40-bar cantilever with a grounded rotational spring at its tip grid about y (CELAS1
    component 5, k = 5 EI/L; or a CBUSH with K5 = k): bending in the x-z plane solves the
    Euler-Bernoulli frequency equation with EI w'' + k w' = 0 and w''' = 0 at the tip (roots
    found here: 11.93, 63.58 Hz), to 0.5 % (measured +0.23, +0.18 %); the x-y plane stays the
    cantilever frequency 8.382 Hz (0.5 %). The spring acts through a stiff arm on the tip grid
    (beam rotations take no spring or MPC in CalculiX)."""
    from scipy.optimize import brentq

    ei = E * I_BAR
    k = 5.0 * ei / 1.0
    bars = "\n".join(f"CBAR,{i + 1},1,{i + 1},{i + 2},0.,1.,0." for i in range(N_BARS))
    celas = convert_bdf(_deck(tmp_path / "c", _beam(bars, "1") + f"\nCELAS1,900,901,{N_BARS + 1},5\nPELAS,901,{k}"),
                        tmp_path / "c", units="m-N-s")
    bush = convert_bdf(_deck(tmp_path / "b", _beam(bars, "1") + f"\nCBUSH,900,901,{N_BARS + 1},,,,,0\n"
                                                                 f"PBUSH,901,K,0.,0.,0.,0.,{k},0."),
                       tmp_path / "b", units="m-N-s")
    assert any("arm" in n for n in celas.notes)

    def det(b):  # w = C1 (cosh - cos) + C2 (sinh - sin), clamped at x = 0; tip conditions, scaled
        ch, c, sh, s = np.cosh(b), np.cos(b), np.sinh(b), np.sin(b)
        m = np.array([[ei * b * b * (ch + c) + k * b * (sh + s), ei * b * b * (sh + s) + k * b * (ch - c)],
                      [sh - s, ch + c]])
        return np.linalg.det(m) / ch**2

    grid = np.linspace(0.5, 9.0, 3000)
    vals = [det(b) for b in grid]
    roots = [brentq(det, grid[i], grid[i + 1]) for i in range(len(grid) - 1) if vals[i] * vals[i + 1] < 0]
    ref = np.array(roots[:2]) ** 2 / (2 * np.pi) * np.sqrt(ei / (RHO * A_BAR))
    assert ref == pytest.approx([11.93, 63.58], abs=0.01)
    for conv in (celas, bush):
        f = _freqs(conv, 4)
        assert f[0] == pytest.approx(_eb(1.8751), rel=0.005)  # x-y plane: no spring
        np.testing.assert_allclose([f[1], f[3]], ref, rtol=0.005)


@needs_ccx
@pytest.mark.parametrize("e, expect_hz", [(0.006, 10.278), (0.0, 7.457)])
def test_stiffener_on_a_shell_strip_is_the_composite_beam(tmp_path, e, expect_hz):
    """A cantilevered aluminium strip (1 m x 40 mm x 2 mm, 40 x 2 CQUAD4, nu = 0) with a 10 mm
    steel CBAR stiffener (nu = 0.3) along its middle grid line: the first bending frequency of the
    composite Euler-Bernoulli beam, EI = sum E_i (I_i + A_i d_i^2) about the modulus-weighted
    neutral axis, to 0.5 %.

    * offset e = 6 mm above the mid-surface (WA = WB = (0, 0, e)): 10.278 Hz (measured -0.02 %):
      the links carry the shell rotations into the offset bar;
    * no offset: 7.457 Hz. The bar's ends are shell grids (knots of CalculiX's expanded elements),
      where an isotropic nu = 0.3 bar ran +7.6 %; the converter writes the bar's material with
      nu = 0 and G = E / (2 (1 + nu)) in its own axes there."""
    ep, tp, b, eb = 7.0e10, 0.002, 0.04, 2.1e11
    nx = 40
    lines = [f"GRID,{j * (nx + 1) + i + 1},,{i / nx},{b * j / 2 - b / 2},0." for j in range(3) for i in range(nx + 1)]
    for j in range(2):
        for i in range(nx):
            n1 = j * (nx + 1) + i + 1
            lines.append(f"CQUAD4,{j * nx + i + 1},1,{n1},{n1 + 1},{n1 + nx + 2},{n1 + nx + 1}")
    offsets = f"\n,,,0.,0.,{e},0.,0.,{e}" if e else ""
    for i in range(nx):
        g = nx + 2 + i
        lines.append(f"CBAR,{1000 + i},2,{g},{g + 1},0.,1.,0.{offsets}")
    lines.append(f"PSHELL,1,1,{tp},1\nMAT1,1,{ep},,0.,2700.\nPBARL,2,3,,BAR\n,{SIDE},{SIDE}\nMAT1,3,{eb},,0.3,{RHO}")
    lines.append(f"SPC1,1,123456,1,{nx + 2},{2 * nx + 3}")
    conv = convert_bdf(_deck(tmp_path, "\n".join(lines)), tmp_path, units="m-N-s")
    ea = np.array([ep * tp * b, eb * A_BAR])
    z = np.array([0.0, e])
    zn = ea @ z / ea.sum()
    ei = ep * (b * tp**3 / 12 + tp * b * zn**2) + eb * (I_BAR + A_BAR * (e - zn) ** 2)
    f_eb = 1.8751**2 / (2 * np.pi) * np.sqrt(ei / (2700 * tp * b + RHO * A_BAR))
    assert f_eb == pytest.approx(expect_hz, abs=1e-3)
    assert _freqs(conv, 2)[0] == pytest.approx(f_eb, rel=0.005)


# --------------------------------------------------------------------------- RBE3 with UM
@needs_ccx
def test_rbe3_um_moves_the_dependency_off_a_held_reference(tmp_path):
    """RBE3 with reference grid 3 midway between grids 1 and 2 (weights 1, components 123), UM =
    grid 1 123, and the reference held (SPC 123): its motion, the average of 1 and 2, is zero, so
    u1 = -u2. With 2 kg on grid 1, 3 kg on grid 2 and grounded springs on grid 2 (1e4 N/m along
    x, 4e4 N/m along y and z): sqrt(k / (m1 + m2)) / (2 pi) = 7.118 Hz (x) and 14.235 Hz (y, z,
    twice), to 1e-4. Without UM the held reference would be the RBE3's dependent."""
    bulk = """
    GRID,1,,-0.1,0.,0.
    GRID,2,,0.1,0.,0.
    GRID,3,,0.,0.,0.
    RBE3,10,,3,123,1.,123,1,2
    ,UM,1,123
    CONM2,21,1,,2.
    CONM2,22,2,,3.
    CELAS2,31,1.e4,2,1
    CELAS2,32,4.e4,2,2
    CELAS2,33,4.e4,2,3
    SPC1,1,123,3
    """
    conv = convert_bdf(_deck(tmp_path, textwrap.dedent(bulk) + _ballast()), tmp_path, units="m-N-s")
    assert any("UM" in n for n in conv.notes)
    f = _freqs(conv, 3)
    np.testing.assert_allclose(f, np.sqrt(np.array([1e4, 4e4, 4e4]) / 5.0) / (2 * np.pi), rtol=1e-4)


def test_rbe3_um_with_wrong_components_refused(tmp_path):
    bulk = """
    GRID,1,,-0.1,0.,0.
    GRID,2,,0.1,0.,0.
    GRID,3,,0.,0.,0.
    RBE3,10,,3,123,1.,123,1,2
    ,UM,1,12
    """
    with pytest.raises(InputError, match="UM components"):
        convert_bdf(_deck(tmp_path, bulk, ""), tmp_path, units="m-N-s")


# --------------------------------------------------------------------------- CBUSH on a CD grid
@needs_ccx
def test_cbush_on_a_grid_with_a_rotated_cd(tmp_path):
    """A grounded CBUSH (CID 0: basic axes; K1, K2, K3 = 1e4, 4e4, 9e4 N/m) on a grid whose
    displacement frame CD is a CORD2R turned 30 degrees about z, carrying 1 kg: the bush acts
    along its element axes whatever the CD, so sqrt(K_i / m) / (2 pi) = 15.92, 31.83, 47.75 Hz
    to 1e-5 (before, a bush on a CD grid was refused). A partial SPC in that CD (a *TRANSFORM)
    on the bush's grid is refused."""
    c, s = np.cos(np.radians(30)), np.sin(np.radians(30))
    bulk = f"""
    CORD2R,5,,0.,0.,0.,0.,0.,1.
    ,{c},{s},0.
    GRID,1,,0.,0.,0.,5
    CBUSH,10,11,1,,,,,0
    PBUSH,11,K,1.e4,4.e4,9.e4
    CONM2,20,1,,1.
    """
    conv = convert_bdf(_deck(tmp_path / "a", textwrap.dedent(bulk) + _ballast(), ""), tmp_path / "a",
                       units="m-N-s")
    f = _freqs(conv, 3)
    np.testing.assert_allclose(f, np.sqrt([1e4, 4e4, 9e4]) / (2 * np.pi), rtol=1e-5)
    with pytest.raises(BdfCardError, match="CBUSH and a partial SPC"):
        convert_bdf(_deck(tmp_path / "b", textwrap.dedent(bulk) + "SPC1,1,1,1\n"), tmp_path / "b", units="m-N-s")
