"""Craig-Bampton units (issue 11, oracle 2) and the real Nastran delivery tests/data/nastran/cb_se_n11.

Oracle 2: a small FE box (a beam segment with two spring-mass oscillators) reduced by
Craig-Bampton with every fixed-interface mode and coupled to the clamped beam carrier by
impedance/mobility, against the beam and the *unreduced* box assembled into one M, C, K and solved
directly (nothing of the impedance/mobility code): 1e-9. With every mode kept the reduction is a
change of coordinates and the carrier has its full modal base, so the two agree to rounding, which
the first coupled resonance (7-9 Hz) amplifies by its Q: with 5 % carrier damping the largest
difference is 2.6e-10 to 5e-10 of the largest response (at 2 % damping, 0.7e-9 to 1.2e-9).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg as sla
from models import beam_carrier

from impmob_uq.equipment.craig_bampton import CraigBamptonModel, craig_bampton_reduce, rigid_body_modes
from impmob_uq.errors import InputError
from impmob_uq.model import CoupledSystem, Excitation
from impmob_uq.solver import solve
from impmob_uq.spectra import FlatSpectrum

NASTRAN = Path(__file__).resolve().parent / "data" / "nastran" / "cb_se_n11"
OP4, PCH, ASM = NASTRAN / "se_test_n11.op4", NASTRAN / "se_test_n11.pch", NASTRAN / "se_test_n11.asm"
XI_BOX = 0.03


# --------------------------------------------------------------------------- a small FE box
def beam_element(le, ei, rho_a):
    k = ei / le**3 * np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                               [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
    m = rho_a * le / 420 * np.array([[156, 22 * le, 54, -13 * le], [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                                     [54, 13 * le, 156, -22 * le], [-13 * le, -3 * le**2, -22 * le, 4 * le**2]])
    return k, m


def box_matrices(span=0.4, n_el=4, ei=600.0, rho_a=2.0, oscillators=((1, 0.3, 150.0), (3, 0.2, 420.0))):
    """Free beam segment (w, theta per node) with spring-mass oscillators (node, mass kg, f Hz) on
    its w DOFs: K, M of (2 (n_el + 1) + n_osc) DOFs, the oscillator masses last."""
    nn = n_el + 1
    n = 2 * nn + len(oscillators)
    K, M = np.zeros((n, n)), np.zeros((n, n))
    k, m = beam_element(span / n_el, ei, rho_a)
    for e in range(n_el):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += k
        M[s, s] += m
    for j, (node, mass, f) in enumerate(oscillators):
        q = 2 * nn + j
        ks = mass * (2 * np.pi * f) ** 2
        w = 2 * node
        K[np.ix_([w, q], [w, q])] += ks * np.array([[1, -1], [-1, 1]])
        M[q, q] += mass
    rigid = np.zeros(n)
    rigid[0:2 * nn:2] = 1.0
    rigid[2 * nn:] = 1.0  # a unit base translation moves every w DOF and the oscillator masses
    return K, M, rigid


def cb_damping(K, M, boundary, xi):
    """Physical damping of the box: modal damping 2 xi omega_q of its fixed-interface modes and none on
    the constraint modes, C = T^-T blockdiag(0, diag(2 xi omega_q)) T^-1 with T the (square)
    Craig-Bampton transformation of every mode, built here from scipy alone."""
    b = np.asarray(boundary)
    i = np.setdiff1d(np.arange(K.shape[0]), b)
    psi = -np.linalg.solve(K[np.ix_(i, i)], K[np.ix_(i, b)])
    lam, phi = sla.eigh(K[np.ix_(i, i)], M[np.ix_(i, i)])
    T = np.zeros_like(K)
    T[b, np.arange(b.size)] = 1.0
    T[np.ix_(i, np.arange(b.size))] = psi
    T[np.ix_(i, b.size + np.arange(i.size))] = phi
    D = np.zeros_like(K)
    D[b.size:, b.size:] = np.diag(2 * xi * np.sqrt(lam))
    Ti = np.linalg.inv(T)
    return Ti.T @ D @ Ti


def direct_beam_with_box(carrier_nodes_dofs, box_boundary, box, f_hz, zeta=0.05):
    """The clamped beam carrier and the full box, one assembled M, C, K (box boundary DOFs merged
    with the carrier DOFs ``carrier_nodes_dofs``); relative coordinates under a unit base
    acceleration. Returns absolute accelerations at the merged DOFs and the forces the carrier
    puts on the box there, (F, b) each."""
    # the full modal base and no static compliance: K^-1 minus the spectral sum would leave a residual
    # of rounding noise of relative size eps cond(K) ~ 1e-8 (tests/models.py modal_carrier)
    car, (Kc, Mc, phi, wn, r) = beam_carrier(carrier_nodes_dofs, zeta=zeta, with_g=False)
    Cc = Mc @ phi @ np.diag(2 * zeta * wn) @ phi.T @ Mc
    Kb, Mb, rb = box
    Cb = cb_damping(Kb, Mb, box_boundary, XI_BOX)
    nc = Kc.shape[0]
    inner = [j for j in range(Kb.shape[0]) if j not in box_boundary]
    where = np.empty(Kb.shape[0], dtype=int)  # box DOF -> assembled DOF
    where[list(box_boundary)] = carrier_nodes_dofs
    where[inner] = nc + np.arange(len(inner))
    n = nc + len(inner)
    K, M, C = np.zeros((n, n)), np.zeros((n, n)), np.zeros((n, n))
    K[:nc, :nc], M[:nc, :nc], C[:nc, :nc] = Kc, Mc, Cc
    K[np.ix_(where, where)] += Kb
    M[np.ix_(where, where)] += Mb
    C[np.ix_(where, where)] += Cb
    R = np.zeros(n)
    R[:nc] = r
    R[where] = rb
    acc, frc = [], []
    for f in f_hz:
        w = 2 * np.pi * f
        z = np.linalg.solve(K - w**2 * M + 1j * w * C, -M @ R)
        a = R - w**2 * z
        zb, ab = z[where], a[where]
        fb = Mb @ ab + (Kb + 1j * w * Cb) @ zb  # the forces on the box at its DOFs (zero off the boundary)
        acc.append(a[carrier_nodes_dofs])
        frc.append(fb[list(box_boundary)])
    return car, np.array(acc), np.array(frc)


F_HZ = np.geomspace(5, 3000, 400)


@pytest.mark.parametrize("case", ["two points", "one point"])
def test_craig_bampton_box_on_the_beam_equals_the_direct_assembled_solve(case):
    box = box_matrices()
    if case == "two points":  # the box bridges beam nodes 4 and 8: (w, theta) of its end nodes
        carrier_dofs, boundary = [6, 7, 14, 15], [0, 1, 8, 9]
    else:  # the box cantilevered from beam node 8
        carrier_dofs, boundary = [14, 15], [0, 1]
    cb = craig_bampton_reduce(box[0], box[1], boundary)
    car, acc, frc = direct_beam_with_box(carrier_dofs, boundary, box, F_HZ)
    labels = [car.dof_labels[i] for i in range(len(carrier_dofs))]
    unit = cb.to_unit("BOX", labels, damping_ratio=XI_BOX)
    if case == "two points":
        assert unit.boundary_stiffness is not None  # a statically indeterminate boundary keeps K_bb
        assert np.linalg.matrix_rank(unit.boundary_stiffness, tol=1e-9 * np.abs(unit.boundary_stiffness).max()) == 2
    else:
        assert unit.boundary_stiffness is None and cb.stiffness_is_zero()  # rigid-body constraint modes
    sysm = CoupledSystem(car, (unit,), Excitation.base(FlatSpectrum(1.0)))
    res = solve(sysm, F_HZ, keep_transfer=True, include_modal=False)
    ix = [car.dof_index(d) for d in labels]
    got_a, got_f = res.h_accel[:, ix, 0], res.h_force[:, ix, 0]
    assert np.max(np.abs(got_a - acc)) / np.max(np.abs(acc)) < 1e-9
    assert np.max(np.abs(got_f - frc)) / np.max(np.abs(frc)) < 1e-9


def test_the_craig_bampton_apparent_mass_is_eq16_with_the_boundary_stiffness():
    """M_bb - K_bb/w^2 + M_bq diag(w^2/(w_q^2 - w^2 + 2j xi w_q w)) M_qb (the module's derivation)
    equals Eq. (16) with L = M_qb, m_B = M_bb - M_bq M_qb, minus K_bb/w^2 (EquipmentUnit), and both equal
    the dynamic condensation of the full damped box, -(D_bb - D_bi D_ii^-1 D_ib)/w^2: 1e-10."""
    K, M, _ = box_matrices()
    b = [0, 1, 8, 9]
    cb = craig_bampton_reduce(K, M, b)
    omega = 2 * np.pi * F_HZ
    direct = cb.apparent_mass_matrix(omega, XI_BOX)
    unit = cb.to_unit("BOX", damping_ratio=XI_BOX)
    eq16 = unit.apparent_mass_matrix(omega)
    C = cb_damping(K, M, b, XI_BOX)
    i = np.setdiff1d(np.arange(K.shape[0]), b)
    cond = []
    for w in omega:
        D = K - w**2 * M + 1j * w * C
        S = D[np.ix_(b, b)] - D[np.ix_(b, i)] @ np.linalg.solve(D[np.ix_(i, i)], D[np.ix_(i, b)])
        cond.append(-S / w**2)
    cond = np.array(cond)
    scale = np.max(np.abs(cond))
    assert np.max(np.abs(direct - cond)) / scale < 1e-10
    assert np.max(np.abs(eq16 - cond)) / scale < 1e-10
    # the rigid mass of the box is the boundary mass on its rigid motions: 0.8 kg beam + 0.5 kg oscillators
    phi = np.zeros((4, 2))
    phi[[0, 2], 0] = 1.0  # heave
    phi[:, 1] = [0.0, 1.0, 0.4, 1.0]  # pitch about the first end: w = x theta
    chk = cb.rigid_body_check(np.column_stack([phi, np.zeros((4, 4))]))
    assert chk.rigid_mass[0, 0] == pytest.approx(0.8 + 0.5, rel=1e-12)
    assert chk.stiffness_residual < 1e-12


def test_rigid_body_modes_of_a_rotated_frame():
    """A point at (1, 0, 0) in a frame rotated 90 deg about z (its x along basic y): a basic rotation
    rz moves it along basic y, i.e. along its own x."""
    beta = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])  # rows: local axes in basic
    phi = rigid_body_modes([[1.0, 0.0, 0.0]], beta[None])
    assert phi[:3, 5] == pytest.approx([1.0, 0.0, 0.0])
    assert phi[:3, 0] == pytest.approx([0.0, -1.0, 0.0])  # basic x is the local -y
    assert phi[3:, 3:] == pytest.approx(beta)


# --------------------------------------------------------------------------- the real OP4 delivery
@pytest.fixture(scope="module")
def delivery():
    pytest.importorskip("pyNastran")
    from impmob_uq.io.equipment_files_cb import read_craig_bampton_op4

    return read_craig_bampton_op4(OP4, punch=PCH, blank_cd="cp")


def test_real_op4_reads_with_the_empty_boundary_dofs_dropped(delivery):
    cb, geom = delivery
    # 66 boundary DOFs (11 grids x 6) then 39 modes; the rotations of the 5 grids on solid elements
    # carry neither stiffness nor mass: dropped with a note, 51 remain
    assert (cb.n_boundary, cb.n_modes) == (51, 39)
    assert "dropped 15 boundary DOFs" in cb.notes[0] and "20110031.rx" in cb.notes[0]
    assert geom.grid_ids[0] == 20110010 and len(geom.grid_ids) == 11
    assert cb.modal_frequency_hz[0] == pytest.approx(365.26, abs=0.01)  # README: first modes about 365-450 Hz
    assert cb.modal_frequency_hz[-1] == pytest.approx(1976.29, abs=0.01)
    # six rigid-body modes and no more: eigenvalues of K_bb below 1e-8 of the largest are the six
    ev = np.linalg.eigvalsh(cb.boundary_stiffness)
    assert np.sum(np.abs(ev) < 1e-8 * ev[-1]) == 6  # observed: 6 below 2.4e-9, then 7.9e-8
    assert not cb.stiffness_is_zero()


def test_real_op4_rigid_body_checks(delivery):
    """K_bb Phi_r = 0 to single precision (the OP4 holds 7 digits); Phi_r^T M_bb Phi_r is a rigid mass
    (20.118 kg, isotropic translations, the same centre of gravity about any reference point,
    positive inertia about it); the effective masses of the 39 modes with the positive
    semi-definite residual make up that rigid mass (94.6 %, 95.0 %, 97.2 % of it in x, y, z)."""
    cb, geom = delivery
    checks = [cb.rigid_body_check(geom.rigid_body_modes(cb.boundary_dofs, ref)) for ref in ((0, 0, 0),
                                                                                               geom.centroid)]
    cgs = [c.cg_m + np.asarray(ref, dtype=float) for c, ref in zip(checks, ((0, 0, 0), geom.centroid))]
    for c in checks:
        assert c.stiffness_residual < 1e-7  # observed 1.9e-8 and 2.7e-8
        assert c.translation_isotropy < 1e-7  # observed 6.3e-9
        assert c.mass_kg == pytest.approx(20.118, abs=1e-3)
        assert np.all(np.linalg.eigvalsh(c.inertia_cg) > 0)  # 0.2246, 0.5505, 0.5526 kg m^2
        total = c.effective_mass.sum(axis=0)
        assert np.allclose(np.diag(c.residual) + total, np.diag(c.rigid_mass), rtol=1e-9)
        assert c.residual_min_eigenvalue > 0  # observed 5e-4 and 1e-2 of the largest
        assert c.effective_fraction[:3] == pytest.approx([0.9456, 0.9503, 0.9721], abs=1e-4)
    assert np.allclose(cgs[0], cgs[1], atol=1e-9)  # (0.2037, 1.0155, 2.5691)
    # the same inertia about the CG from either reference point, to the single precision of the file: about
    # the basic origin J is 154 kg m^2 and the parallel-axis term takes 153.5 of it (observed 8.4e-7 kg m^2)
    assert np.max(np.abs(checks[1].inertia_cg - checks[0].inertia_cg)) < 1e-5


def test_real_op4_frames_are_checked_by_the_rigid_body_modes(delivery):
    """Read with Nastran's rule for the two grids with a blank CD (basic), K_bb no longer annihilates
    the rigid motions (0.9 %) and the translational mass is anisotropic (0.95 %): the matrices are
    in those grids' CP frame, which the check reveals."""
    from impmob_uq.io.equipment_files_cb import read_craig_bampton_op4

    cb, geom = read_craig_bampton_op4(OP4, punch=PCH)  # blank_cd = "basic"
    c = cb.rigid_body_check(geom.rigid_body_modes(cb.boundary_dofs, geom.centroid))
    assert c.stiffness_residual > 1e-3 and c.translation_isotropy > 1e-3  # observed 0.0117, 0.0095


def test_real_op4_units(delivery):
    cb, geom = delivery
    unit = cb.to_unit("SE111", damping_ratio=0.02)
    assert unit.n_dof == 51 and unit.boundary_stiffness is not None and unit.n_modes == 39
    omega = 2 * np.pi * np.geomspace(20, 2000, 50)
    a, b = unit.apparent_mass_matrix(omega), cb.apparent_mass_matrix(omega, 0.02)
    # the unit's K_bb and m_B have their rounding-level negative eigenvalues (1e-9 of the largest, single
    # precision) clipped to zero: observed 4e-10
    assert np.max(np.abs(a - b)) / np.max(np.abs(b)) < 1e-8
    phi = geom.rigid_body_modes(cb.boundary_dofs, geom.centroid)
    refs = [f"SE111.{d}" for d in ("x", "y", "z", "rx", "ry", "rz")]
    rigid = cb.to_rigid_unit("SE111", phi, [f"c.{d}" for d in cb.boundary_dofs], refs, damping_ratio=0.02)
    assert rigid.attachment.shape == (51, 6) and rigid.reference_dofs == tuple(refs)
    chk = cb.rigid_body_check(phi)
    assert np.allclose(rigid.rigid_mass, chk.rigid_mass, rtol=1e-9, atol=1e-9 * np.abs(chk.rigid_mass).max())


def test_real_op4_the_asm_file_gives_the_same_split_and_geometry(delivery):
    from impmob_uq.io.equipment_files_cb import read_craig_bampton_op4

    cb, geom = delivery
    cb2, geom2 = read_craig_bampton_op4(OP4, punch=ASM, blank_cd="cp")  # SECONCT instead of EXTRN
    assert cb2.boundary_dofs == cb.boundary_dofs and np.array_equal(cb2.boundary_mass, cb.boundary_mass)
    assert np.allclose(geom2.positions, geom.positions) and np.allclose(geom2.frames, geom.frames)
    cb3, geom3 = read_craig_bampton_op4(OP4, n_boundary=66)  # by count: names b1..b66, no geometry
    assert geom3 is None and cb3.n_boundary == 51 and cb3.boundary_dofs[0] == "b1"


def test_bad_craig_bampton_deliveries(tmp_path, delivery):
    from impmob_uq.io.equipment_files_cb import read_craig_bampton_op4

    with pytest.raises(InputError, match=r"no matrix named \['KXX'\]; the file holds .*'KAA'"):
        read_craig_bampton_op4(OP4, stiffness="KXX", n_boundary=66)
    with pytest.raises(InputError, match=r"K_bq is not zero|M_qq is not a positive diagonal"):
        read_craig_bampton_op4(OP4, n_boundary=60)
    with pytest.raises(InputError, match=r"n_boundary = 60 but the punch file's EXTRN lists 66"):
        read_craig_bampton_op4(OP4, n_boundary=60, punch=PCH)
    with pytest.raises(InputError, match=r"boundary DOFs \['b22', 'b23', 'b24'.*neither stiffness nor mass"):
        read_craig_bampton_op4(OP4, n_boundary=66, drop_empty=False)
    with pytest.raises(InputError, match=r"the boundary/modal split is unknown"):
        read_craig_bampton_op4(OP4)
    (tmp_path / "empty.pch").write_text("$ nothing\nGRID    1               0.      0.      0.\n")
    with pytest.raises(InputError, match=r"no EXTRN or SECONCT card"):
        read_craig_bampton_op4(OP4, punch=tmp_path / "empty.pch")
    cb, _ = delivery
    with pytest.raises(InputError, match=r"residual mass M_bb - M_bq M_qb is not positive semi-definite"):
        CraigBamptonModel(cb.boundary_dofs, cb.boundary_mass, 1.2 * cb.coupling_mass, cb.modal_frequency_hz,
                          cb.boundary_stiffness)


def test_npz_and_csv_deliveries_read_back(tmp_path):
    from impmob_uq.io.equipment_files_cb import read_craig_bampton_csv, read_craig_bampton_npz

    K, M, _ = box_matrices()
    cb = craig_bampton_reduce(K, M, [0, 1, 8, 9], boundary_dofs=["A.z", "A.ry", "B.z", "B.ry"])
    np.savez(tmp_path / "cb.npz", boundary_mass=cb.boundary_mass, coupling_mass=cb.coupling_mass,
             modal_frequency_hz=cb.modal_frequency_hz, boundary_stiffness=cb.boundary_stiffness,
             boundary_dofs=np.array(cb.boundary_dofs))
    got = read_craig_bampton_npz(tmp_path / "cb.npz")
    assert got.boundary_dofs == cb.boundary_dofs and np.array_equal(got.coupling_mass, cb.coupling_mass)
    # the participation factors and K_qq instead of M_bq and the frequencies
    np.savez(tmp_path / "cb2.npz", boundary_mass=cb.boundary_mass, participation=cb.coupling_mass.T,
             modal_stiffness=np.diag((2 * np.pi * cb.modal_frequency_hz) ** 2),
             boundary_stiffness=cb.boundary_stiffness)
    got = read_craig_bampton_npz(tmp_path / "cb2.npz")
    assert np.array_equal(got.coupling_mass, cb.coupling_mass) and got.boundary_dofs[0] == "b1"
    assert np.allclose(got.modal_frequency_hz, cb.modal_frequency_hz, rtol=1e-14)
    # the full reduced matrices as labelled CSV, boundary first then q1..q8
    nq = cb.n_modes
    Kr = sla.block_diag(cb.boundary_stiffness, np.diag((2 * np.pi * cb.modal_frequency_hz) ** 2))
    Mr = np.block([[cb.boundary_mass, cb.coupling_mass], [cb.coupling_mass.T, np.eye(nq)]])
    names = list(cb.boundary_dofs) + [f"q{i + 1}" for i in range(nq)]
    for name, mat in (("m.csv", Mr), ("k.csv", Kr)):
        with open(tmp_path / name, "w") as fh:
            fh.write("dof," + ",".join(names) + "\n")
            for n, row in zip(names, mat):
                fh.write(n + "," + ",".join(repr(float(x)) for x in row) + "\n")
    got = read_craig_bampton_csv(tmp_path / "m.csv", tmp_path / "k.csv")
    assert got.boundary_dofs == cb.boundary_dofs
    assert np.allclose(got.modal_frequency_hz, cb.modal_frequency_hz, rtol=1e-12)
    assert np.allclose(np.abs(got.coupling_mass), np.abs(cb.coupling_mass), rtol=1e-12, atol=1e-15)
    (tmp_path / "bad.npz").write_bytes(b"")
    np.savez(tmp_path / "partial.npz", boundary_mass=cb.boundary_mass)
    with pytest.raises(InputError, match=r"lacks array\(s\) \['coupling_mass', 'modal_frequency_hz'\]"):
        read_craig_bampton_npz(tmp_path / "partial.npz")


# --------------------------------------------------------------------------- study-file kind "craig_bampton"
EQUIPMENT = Path(__file__).resolve().parent / "data" / "equipment"


def _read_cb(data, plate=False, base=EQUIPMENT):
    from impmob_uq.study.config_measured import MEASURED_UNIT_KEYS, read_craig_bampton_unit
    from impmob_uq.study.config_reader import Problems, Table

    problems = Problems()
    keys = ("name", "kind", "position_m", "total_mass_kg", "q", "damping", "description", "source") + \
        MEASURED_UNIT_KEYS
    return read_craig_bampton_unit(Table(problems, "units[0]", dict(data), keys, base), "BOX", plate), problems.items


def test_study_file_craig_bampton_npz_gives_the_oracle_unit():
    """The shipped cb_box.npz (make_equipment_data.py: the box of oracle 2) read through the study-file
    kind gives the same unit as the reduction in the test, so the same coupled response (oracle 2)."""
    b, problems = _read_cb({"kind": "craig_bampton", "file": "cb_box.npz", "q": 1 / (2 * XI_BOX),
                            "interface_dofs": ["d6", "d7", "d14", "d15"]})
    assert not problems, problems
    unit = b.build(None)
    K, M, _ = box_matrices()
    ref = craig_bampton_reduce(K, M, [0, 1, 8, 9]).to_unit("BOX", ["d6", "d7", "d14", "d15"], damping_ratio=XI_BOX)
    assert b.dofs == ["d6", "d7", "d14", "d15"] and b.n_modes == ref.n_modes == 8
    omega = 2 * np.pi * F_HZ
    assert np.array_equal(unit.apparent_mass_matrix(omega), ref.apparent_mass_matrix(omega))
    # points: boundary A and B onto carrier points; dofs keeps the z DOFs only (a 2-DOF sub-block)
    b, problems = _read_cb({"kind": "craig_bampton", "file": "cb_box.npz", "damping": 0.03, "dofs": ["z"],
                            "points": [{"boundary": "A", "point": "P1", "position_m": [0.1, 0.2]},
                                       {"boundary": "B", "point": "P2", "position_m": [0.5, 0.2]}]}, plate=True)
    assert not problems, problems
    assert b.dofs == ["P1.z", "P2.z"] and b.points == [("P1.z", [0.1, 0.2]), ("P2.z", [0.5, 0.2])]
    assert b.build(None).boundary_stiffness.shape == (2, 2)


def test_study_file_craig_bampton_op4_with_its_punch_file(tmp_path):
    pytest.importorskip("pyNastran")
    import shutil

    for f in (OP4, PCH):
        shutil.copy(f, tmp_path / f.name)
    grids = ["20110010", "20110020", "20110030", "20110031", "20110032", "20110033", "20110034", "20110035",
             "20110036", "20110037", "20110038"]
    b, problems = _read_cb({"kind": "craig_bampton", "file": OP4.name, "punch_file": PCH.name, "blank_cd": "cp",
                            "q": 25, "points": [{"boundary": g, "point": f"SE.p{i + 1}"} for i, g in enumerate(grids)]},
                           base=tmp_path)
    assert not problems, problems
    assert len(b.dofs) == 51 and b.dofs[:2] == ["SE.p1.x", "SE.p1.y"] and b.n_modes == 39
    assert any("dropped 15 boundary DOFs" in n for n in b.notes)
    unit = b.build(None)
    assert unit.damping_ratio == pytest.approx(np.full(39, 0.02))
    # problems: a missing point, the wrong matrix name, keys of another format, no damping
    assert any("K_bb projected off the rigid-body motions" in n for n in b.notes)
    _, problems = _read_cb({"kind": "craig_bampton", "file": OP4.name, "punch_file": PCH.name, "q": 25,
                            "blank_cd": "cp",
                            "points": [{"boundary": g, "point": f"SE.p{i}"} for i, g in enumerate(grids[:-1])]},
                           base=tmp_path)
    assert any(p.startswith("units[0].points:") and "['20110038'] have no" in p for p in problems), problems
    # Nastran's rule for the blank CD fields: the rigid-body check refuses the frames, naming blank_cd
    _, problems = _read_cb({"kind": "craig_bampton", "file": OP4.name, "punch_file": PCH.name, "q": 25,
                            "points": [{"boundary": g, "point": f"SE.p{i}"} for i, g in enumerate(grids)]},
                           base=tmp_path)
    assert any(p.startswith("units[0].punch_file:") and "try blank_cd = 'cp'" in p for p in problems), problems
    _, problems = _read_cb({"kind": "craig_bampton", "file": OP4.name, "n_boundary": 66, "stiffness_matrix": "KXX",
                            "q": 25, "interface_dofs": ["a"]}, base=tmp_path)
    assert any(p.startswith("units[0].file:") and "no matrix named ['KXX']" in p for p in problems), problems
    _, problems = _read_cb({"kind": "craig_bampton", "file": "cb_box.npz", "n_boundary": 4, "q": 25,
                            "interface_dofs": ["d6", "d7", "d14", "d15"]})
    assert any(p.startswith("units[0].n_boundary:") and "only for an OP4 file" in p for p in problems), problems
    _, problems = _read_cb({"kind": "craig_bampton", "file": "cb_box.npz", "interface_dofs": ["d6", "d7", "d14"]})
    assert any("missing; give one of ['q', 'damping']" in p for p in problems), problems
    assert any(p.startswith("units[0].interface_dofs:") and "3 labels for 4 boundary DOFs" in p for p in problems)


def test_a_study_file_with_a_craig_bampton_unit_loads_and_solves(tmp_path):
    """tests/data/study_table.toml with its two units replaced by the shipped cb_box.npz bridging the
    carrier points A and B on their z DOFs (the box's rotations held to the base motion): the unit is
    the model's z sub-block with its 2 x 2 boundary stiffness, and the solve gives the same PSDs as the
    unit built by hand from the same file."""
    import shutil
    from dataclasses import replace

    from impmob_uq.io.equipment_files_cb import read_craig_bampton_npz
    from impmob_uq.study.config import load_study

    data = Path(__file__).resolve().parent / "data"
    for f in ("study_table_modes.csv", "study_table_compliance.csv", "study_input_psd.csv"):
        shutil.copy(data / f, tmp_path / f)
    shutil.copy(EQUIPMENT / "cb_box.npz", tmp_path / "cb_box.npz")
    text = (data / "study_table.toml").read_text()
    start, end = text.index("[[units]]"), text.index("[excitation]")
    units = ('[[units]]\nname = "BOX"\nkind = "craig_bampton"\nfile = "cb_box.npz"\nq = 20\ndofs = ["z"]\n'
             '[[units.points]]\nboundary = "A"\npoint = "A"\n[[units.points]]\nboundary = "B"\npoint = "B"\n\n')
    text = text[:start] + units + text[end:]
    text = text.replace('target = "unit:*.frequency[*]"', 'target = "unit:BOX.frequency[*]"')
    (tmp_path / "cb.toml").write_text(text)
    study = load_study(tmp_path / "cb.toml")
    (unit,) = study.system.units
    assert unit.interface_dofs == ("A.z", "B.z") and unit.boundary_stiffness.shape == (2, 2) and unit.n_modes == 8
    assert {f"BOX.f{i}" for i in range(1, 9)} <= set(study.space.names)
    cb = read_craig_bampton_npz(EQUIPMENT / "cb_box.npz")
    z = [0, 2]  # A.z, B.z
    sub = CraigBamptonModel(("A.z", "B.z"), cb.boundary_mass[np.ix_(z, z)], cb.coupling_mass[z],
                            cb.modal_frequency_hz, cb.boundary_stiffness[np.ix_(z, z)])
    by_hand = sub.to_unit("BOX", ("A.z", "B.z"), damping_ratio=0.5 / 20)
    a = solve(study.system, study.f_hz)
    b = solve(replace(study.system, units=(by_hand,)), study.f_hz)
    assert np.array_equal(a.psd, b.psd)


def test_real_op4_rigid_motion_carries_the_rigid_mass_at_low_frequency(delivery):
    """A rigid z translation of the boundary: K_bb does not resist it, so r^T M~ r -> the z rigid mass of
    the check, 20.118 kg, as omega -> 0. The single-precision K_bb leaves K_bb Phi_r at 2.7e-8 of its
    size, which -K_bb / omega^2 turns into a spurious mass growing as 1 / omega^2: +0.045 kg at 1 Hz,
    +4.5 kg (22 %) at 0.1 Hz. Projected off the rigid motions (K_bb changes by 5e-9 of its largest
    entry) the 0.1 Hz value is the rigid mass to 1e-7 and the 20 Hz value unchanged to 1e-5."""
    cb, geom = delivery
    phi = geom.rigid_body_modes(cb.boundary_dofs, geom.centroid)
    mz = cb.rigid_body_check(phi).rigid_mass[2, 2]
    assert mz == pytest.approx(20.118, abs=1e-3)
    r = phi[:, 2]
    omega = 2 * np.pi * np.array([0.1, 1.0, 20.0])
    raw = np.real(np.einsum("i,fij,j->f", r, cb.apparent_mass_matrix(omega, 0.02), r))
    proj = cb.project_rigid_body_modes(phi)
    assert "K_bb projected off the rigid-body motions" in proj.notes[-1]
    assert np.max(np.abs(proj.boundary_stiffness @ phi)) < 1e-12 * np.max(np.abs(proj.boundary_stiffness))
    fixed = np.real(np.einsum("i,fij,j->f", r, proj.apparent_mass_matrix(omega, 0.02), r))
    assert raw[0] / mz - 1 > 0.1  # observed 0.223
    assert fixed[0] == pytest.approx(mz, rel=1e-7)  # observed 2.4e-8 (the modes' (0.1/365)^2)
    assert fixed[2] == pytest.approx(raw[2], rel=1e-5)
    # with the wrong frames (blank CD as basic) the projection is refused: K_bb Phi_r is 0.9 %, not rounding
    from impmob_uq.io.equipment_files_cb import read_craig_bampton_op4

    bad, g = read_craig_bampton_op4(OP4, punch=PCH)
    with pytest.raises(InputError, match=r"does not annihilate the rigid-body motions .*try blank_cd = 'cp'"):
        bad.project_rigid_body_modes(g.rigid_body_modes(bad.boundary_dofs, g.centroid))
