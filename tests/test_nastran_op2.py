"""Nastran SOL 103 OP2 -> modes and carrier (impmob_uq.fe.nastran_op2).

Oracles: the real NX Nastran OP2 of tests/data/nastran/plate_py (frequencies and eigenvectors as
pyNastran reads them; its six rigid-body modes give the plate's mass, centre of gravity and
inertia in closed form), and a space truss held at its base solved directly here (eigenpairs,
constraint forces and the exact participation factors phi^T M D), written to an OP2 with
pyNastran's writer in the layout NX uses (OUGV1 eigenvectors in each GRID's CD frame, OQG1 SPC
forces).
"""

from __future__ import annotations

import copy
import math
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from impmob_uq.errors import InputError

pytest.importorskip("pyNastran")

from impmob_uq.fe import nastran_op2
from impmob_uq.fe.nastran_bdf import unit_system
from impmob_uq.fe.nastran_op2 import carrier_from_op2, read_op2_modes
from impmob_uq.io.nastran import pynastran, quiet

DATA = Path(__file__).parent / "data" / "nastran"
PLATE_OP2 = DATA / "plate_py.op2"
PLATE_DAT = DATA / "plate_py.dat"


def _rigid(points, ref):
    rows = []
    for p in points:
        r = np.asarray(p, float) - ref
        rows.append(np.hstack([np.eye(3), -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])]))
    return np.vstack(rows)


# --------------------------------------------------------------------------- the real plate
def test_plate_op2_frequencies_and_shapes_are_nastrans():
    """Frequencies sqrt(|lambda|)/(2 pi) of pyNastran's eigenvalues (elastic 6333.0, 7495.5,
    16238, 17162 Hz) and shapes = pyNastran's arrays / sqrt(M) (translations) and / (sqrt(M) L)
    (rotations) (in-lbf-s: M = 175.127 kg, L = 0.0254 m)."""
    with quiet():
        raw = pynastran("op2.op2").read_op2(str(PLATE_OP2), debug=None).eigenvectors[1]
    modes = read_op2_modes(PLATE_OP2, units="in-lbf-s", grids=[1, 116, 231])
    np.testing.assert_allclose(modes.frequency_hz, np.sqrt(np.abs(raw.eigns)) / (2 * np.pi))
    np.testing.assert_allclose(modes.frequency_hz[6:], [6333.01, 7495.46, 16238.46, 17161.51], rtol=1e-6)
    us = unit_system("in-lbf-s")
    ids = list(raw.node_gridtype[:, 0])
    for j, g in enumerate((1, 116, 231)):
        ref = raw.data[:, ids.index(g), :].astype(float)
        np.testing.assert_allclose(modes.shapes[:, j, :3], ref[:, :3] / math.sqrt(us.mass_kg))
        np.testing.assert_allclose(modes.shapes[:, j, 3:], ref[:, 3:] / (math.sqrt(us.mass_kg) * us.length_m))
    assert modes.frames == "assumed basic" and modes.positions_m is None


def test_plate_rigid_modes_give_the_plate_mass_cg_and_inertia():
    """The six mass-normalized rigid-body modes Phi_R = D A (D the rigid-body motion of every GRID
    about the origin) give the rigid mass matrix M_R = (A A^T)^-1: mass rho t a b = 7.3315e-4 *
    0.125 * 2 * 1 lbf s^2/in = 0.032099 kg, CG at the plate centre (1, 0.5, 0) in, inertia about
    z through the CG m ((a^2 + b^2)/12 + h^2/3) (a = 2 in, b = 1 in, masses lumped at the grids
    h = 0.1 in apart; +0.8 % over the continuous plate) to 1e-4."""
    modes = read_op2_modes(PLATE_OP2, units="in-lbf-s", bdf_path=PLATE_DAT)
    x = modes.positions_m
    d = _rigid(x, np.zeros(3))  # (3 n, 6) translations
    phi = modes.shapes[:6, :, :3].reshape(6, -1).T  # (3 n, 6)
    a = np.linalg.lstsq(d, phi, rcond=None)[0]
    assert np.abs(d @ a - phi).max() < 1e-4 * np.abs(phi).max()  # they are rigid-body motions
    mr = np.linalg.inv(a @ a.T)
    inch = 0.0254
    mass = 7.3315e-4 * 0.125 * 2.0 * unit_system("in-lbf-s").mass_kg
    np.testing.assert_allclose(np.diag(mr)[:3], mass, rtol=1e-4)
    # M_R[:3, 3:] = -m skew(c): c from the coupling block
    cx, cy, cz = mr[1, 5] / mass, -mr[0, 5] / mass, mr[0, 4] / mass
    np.testing.assert_allclose([cx, cy, cz], [1.0 * inch, 0.5 * inch, 0.0], atol=1e-4 * inch)
    izz_cg = mr[5, 5] - mass * (cx**2 + cy**2)
    # NX lumps the plate's mass at the grids (h = 0.1 in): <x^2> = a^2/12 + h^2/6 per axis
    h = 0.1 * inch
    assert izz_cg == pytest.approx(mass * (((2 * inch) ** 2 + inch**2) / 12 + h**2 / 3), rel=1e-4)


def test_plate_carrier_errors_name_the_fix(tmp_path):
    with pytest.raises(InputError, match="rigid-body mode"):
        carrier_from_op2(PLATE_OP2, {"A": (116, ("z",))}, units="in-lbf-s")
    with pytest.raises(InputError, match=r"no GRID \[9999\].*DISP\(PLOT\) = ALL"):
        carrier_from_op2(PLATE_OP2, {"A": (9999, ("z",))}, units="in-lbf-s")
    with pytest.raises(InputError, match="units"):
        carrier_from_op2(PLATE_OP2, {"A": (116, ("z",))}, units="in-N-parsec")
    with pytest.raises(InputError, match="does not exist"):
        carrier_from_op2(tmp_path / "none.op2", {"A": (116, ("z",))}, units="in-lbf-s")


# --------------------------------------------------------------------------- a truss held at its base
# mm; small enough that the rotational effective masses [kg m^2] stay below the mass [kg], which
# Carrier checks for every direction
BASE = 0.3 * np.array([[0.0, 0.0, 0.0], [1000.0, 0.0, 0.0], [0.0, 1000.0, 0.0]])
TOP = 0.3 * np.array([[200.0, 200.0, 1000.0], [1000.0, 100.0, 1100.0], [100.0, 900.0, 900.0]])
GRIDS = [1, 2, 3, 4, 5, 6]
CD_FRAME = 7  # GRID 5's displacement frame: turned 30 deg about z, then 20 deg about x


def _frame_axes():
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    rz = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1.0]])
    c, s = math.cos(math.radians(20)), math.sin(math.radians(20))
    rx = np.array([[1, 0, 0], [0, c, s], [0, -s, c]])
    return rx @ rz  # rows: local axes in basic


def _truss():
    """Space truss (mm-N-t): 12 bars E A = 2e6 N each, consistent bar mass 1e-4 t per bar plus
    2e-3 t on each top grid; base grids held. Returns K, M (18 x 18, translations), positions."""
    x = np.vstack([BASE, TOP])
    bars = [(i, j) for i in range(3) for j in range(3, 6)] + [(3, 4), (4, 5), (3, 5)]
    k = np.zeros((18, 18))
    m = np.zeros((18, 18))
    for i, j in bars:
        e = x[j] - x[i]
        length = np.linalg.norm(e)
        e = e / length
        kk = 2e6 / length * np.outer(e, e)
        mb = 1e-4
        for a, b, sk, sm in ((i, i, 1, 2), (j, j, 1, 2), (i, j, -1, 1), (j, i, -1, 1)):
            k[3 * a:3 * a + 3, 3 * b:3 * b + 3] += sk * kk
            m[3 * a:3 * a + 3, 3 * b:3 * b + 3] += mb / 6 * sm * np.eye(3)
    for t in range(3, 6):
        m[3 * t:3 * t + 3, 3 * t:3 * t + 3] += 2e-3 * np.eye(3)
    return k, m, x


def _truss_solution():
    k, m, x = _truss()
    f, b = slice(9, 18), slice(0, 9)
    # K phi = lam M phi on the free DOFs, through the Cholesky factor of M
    lc = np.linalg.cholesky(m[f, f])
    a = np.linalg.solve(lc, np.linalg.solve(lc, k[f, f]).T).T
    lam, y = np.linalg.eigh(0.5 * (a + a.T))
    phi = np.linalg.solve(lc.T, y)  # mass-normalized, (9, 9)
    q = k[b, f] @ phi - (m[b, f] @ phi) * lam[None, :]  # (9, n) constraint forces on the structure
    full = np.zeros((18, 9))
    full[f] = phi
    return lam, full, q, k, m, x


def _write_op2(path: Path, lam, shapes_local, spc_local):
    """An OP2 with eigenvectors (n, 6 grids, 6) and SPC forces in the grids' CD frames, from the
    real NX plate OP2 as the template of the headers."""
    op2 = pynastran("op2.op2")
    tabs = pynastran("op2.tables.oqg_constraintForces.oqg_spc_forces")
    with quiet():
        res = op2.read_op2(str(PLATE_OP2), debug=None)
        res.op2_results.strain_energy.cquad4_strain_energy = {}
        ev = res.eigenvectors[1]
        n = lam.size
        ev.ntimes = n
        ev.ntotal = len(GRIDS)
        ev._times = np.arange(1, n + 1, dtype=ev._times.dtype)
        ev.modes = np.arange(1, n + 1, dtype=np.int32)
        ev.eigns = list(lam)
        ev.mode_cycles = list(np.sqrt(lam) / (2 * np.pi))
        ev.node_gridtype = np.array([[g, 1] for g in GRIDS], dtype=np.int32)
        ev.data = shapes_local.astype(np.float32)
        sp = tabs.RealSPCForcesArray(copy.deepcopy(ev.data_code), True, 1, None)
        sp.table_name = "OQG1"
        sp.table_code = 3
        for attr in ("ntimes", "ntotal", "_times", "modes", "eigns", "mode_cycles", "node_gridtype"):
            setattr(sp, attr, copy.deepcopy(getattr(ev, attr)))
        sp.nnodes = len(GRIDS)
        sp.data = spc_local.astype(np.float32)
        sp.is_built = True
        res.spc_forces[1] = sp
        res.write_op2(str(path), post=-1, endian=b"<", nastran_format="nx")


@pytest.fixture(scope="module")
def truss_files(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("truss")
    lam, phi, q, k, m, x = _truss_solution()
    n = lam.size
    t5 = _frame_axes()
    shapes = np.zeros((n, 6, 6))
    shapes[:, :, :3] = phi.T.reshape(n, 6, 3)
    shapes[:, 4, :3] = shapes[:, 4, :3] @ t5.T  # GRID 5 in its CD frame: v_local = T v_basic
    spc = np.zeros((n, 6, 6))
    spc[:, :3, :3] = q.T.reshape(n, 3, 3)
    op2_path = tmp / "truss.op2"
    _write_op2(op2_path, lam, shapes, spc)
    lines = ["SOL 103", "CEND", "BEGIN BULK"]
    o = np.zeros(3)
    lines.append(f"CORD2R,{CD_FRAME},,{o[0]},{o[1]},{o[2]},{t5[2][0]},{t5[2][1]},{t5[2][2]},+C")
    lines.append(f"+C,{t5[0][0]},{t5[0][1]},{t5[0][2]}")
    for g, p in zip(GRIDS, x):
        lines.append(f"GRID,{g},,{p[0]},{p[1]},{p[2]}" + (f",{CD_FRAME}" if g == 5 else ""))
    lines.append("ENDDATA")
    bdf_path = tmp / "truss.bdf"
    bdf_path.write_text("\n".join(lines) + "\n")
    return SimpleNamespace(op2=op2_path, bdf=bdf_path, lam=lam, phi=phi, q=q, k=k, m=m, x=x)


def _exact_participation(t, directions, ref_mm):
    """phi^T M D_r over every DOF (held ones included), SI."""
    us = unit_system("mm-N-t")
    out = []
    for d in directions:
        if d in "xyz":
            dv = np.tile(np.eye(3)["xyz".index(d)], 6)
        else:
            axis = np.eye(3)[["rx", "ry", "rz"].index(d)]
            dv = np.cross(axis, t.x - ref_mm).ravel()
        lnr = t.phi.T @ t.m @ dv
        out.append(lnr * math.sqrt(us.mass_kg) * (us.length_m if d not in "xyz" else 1.0))
    return np.array(out).T


def test_truss_carrier_from_spc_forces_matches_direct_solve(truss_files):
    """Carrier from the truss OP2 (mm-N-t, GRID 5 in a rotated CD frame read from the deck):
    frequencies sqrt(lambda)/(2 pi), shapes at the top grids in the basic frame (/ sqrt(M)),
    and participation factors from the constraint forces equal to the exact phi^T M D (held
    DOFs and the consistent-mass coupling included) to float32 rounding (1e-5), for x, y, z and
    the rotations about a reference point."""
    t = truss_files
    us = unit_system("mm-N-t")
    ref_mm = np.array([90.0, 90.0, 0.0])
    directions = ("x", "y", "z", "rx", "ry", "rz")
    carrier, report = carrier_from_op2(
        t.op2, {"T4": (4, ("x", "y", "z")), "T5": (5, ("x", "y", "z"))}, units="mm-N-t",
        directions=directions, base_reference_m=ref_mm * 1e-3, mass_kg=7.2, bdf_path=t.bdf)
    assert report.participation_source == "SPC forces"
    assert report.frames == "bdf"
    np.testing.assert_allclose(carrier.natural_frequency_hz, np.sqrt(t.lam) / (2 * np.pi), rtol=1e-6)
    expect = t.phi[9:15].T / math.sqrt(us.mass_kg)  # grids 4 and 5, x y z
    scale = np.abs(expect).max()
    np.testing.assert_allclose(carrier.mode_shapes, expect, atol=2e-6 * scale)
    lnr = _exact_participation(t, directions, ref_mm)
    for j, d in enumerate(directions):
        np.testing.assert_allclose(carrier.participation[:, j], lnr[:, j], atol=1e-5 * np.abs(lnr[:, j]).max(),
                                   err_msg=d)
    assert carrier.dof_labels == ("T4.x", "T4.y", "T4.z", "T5.x", "T5.y", "T5.z")
    # rigid shapes: unit translation; rotation rz about ref moves T4 by rz x (x - ref)
    np.testing.assert_allclose(carrier.rigid_shapes[0], [1, 0, 0, 1, 0, 0])
    r4 = (TOP[0] - ref_mm) * 1e-3
    np.testing.assert_allclose(carrier.rigid_shapes[5][:3], np.cross([0, 0, 1.0], r4))


def test_truss_meffmass_route_and_mass_checks(truss_files, monkeypatch):
    """With MEFFMASS output (MPFACS, RBMASS) in the file, the participation factors are Nastran's
    (here the exact ones written as MPFACS) and the mass is RBMASS; a stated mass that disagrees
    with the file's by more than 1 % is a units error; a file with neither MEFFMASS nor SPC forces
    names both requests."""
    t = truss_files
    us = unit_system("mm-N-t")
    lnr_si = _exact_participation(t, ("x", "y", "z", "rx", "ry", "rz"), np.zeros(3))
    sc = np.array([math.sqrt(us.mass_kg)] * 3 + [math.sqrt(us.mass_kg) * us.length_m] * 3)
    mass_t = 6e-3 + 12 * 1e-4
    real_read = nastran_op2._read

    def with_meff(path):
        res = real_read(path)
        res.matrices["MPFACS"] = SimpleNamespace(data=(lnr_si / sc).T)
        res.matrices["RBMASS"] = SimpleNamespace(data=np.diag([mass_t] * 3 + [1.0] * 3))
        return res

    monkeypatch.setattr(nastran_op2, "_read", with_meff)
    carrier, report = carrier_from_op2(t.op2, {"T4": (4, ("z",))}, units="mm-N-t")
    assert report.participation_source == "MEFFMASS (MPFACS)"
    assert report.mass_kg == pytest.approx(mass_t * 1000.0)
    np.testing.assert_allclose(carrier.participation, lnr_si[:, :3])
    with pytest.raises(InputError, match="stated units are not the run's"):
        carrier_from_op2(t.op2, {"T4": (4, ("z",))}, units="mm-N-t", mass_kg=7.2 * 2)

    def bare(path):
        res = real_read(path)
        res.spc_forces = {}
        return res

    monkeypatch.setattr(nastran_op2, "_read", bare)
    with pytest.raises(InputError, match=r"MEFFMASS\(PLOT,PARTFAC\) = YES or SPCFORCES\(PLOT\) = ALL"):
        carrier_from_op2(t.op2, {"T4": (4, ("z",))}, units="mm-N-t", mass_kg=7.2)


def test_truss_bad_input(truss_files):
    t = truss_files
    with pytest.raises(InputError, match="mass is not in the file"):
        carrier_from_op2(t.op2, {"T4": (4, ("z",))}, units="mm-N-t")
    with pytest.raises(InputError, match="highest mode"):
        carrier_from_op2(t.op2, {"T4": (4, ("z",))}, units="mm-N-t", mass_kg=7.2, max_frequency_hz=1e6)
    with pytest.raises(InputError, match="rotations, which need"):
        carrier_from_op2(t.op2, {"T4": (4, ("z",))}, units="mm-N-t", mass_kg=7.2, directions=("rz",))
    # a stated mass below the modes' effective masses (7.2 kg truss): wrong units or mass
    with pytest.raises(InputError, match="sum to"):
        carrier_from_op2(t.op2, {"T4": (4, ("z",))}, units="mm-N-t", mass_kg=1.0)
    with pytest.raises(InputError, match="interface.T4.dofs"):
        carrier_from_op2(t.op2, {"T4": (4, ("w",))}, units="mm-N-t", mass_kg=7.2)
