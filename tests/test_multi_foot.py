"""6-DOF and multi-foot units from effective-mass tables (issue 11), against direct solves.

Oracles (none uses the impedance/mobility code or impmob_uq.equipment):

1. A physical unit (a rigid box of point masses with internal spring-mass-dampers,
   ``tests/models.py::BoxUnit``) on a 3-D frame grillage (``grillage``, six DOFs per node,
   clamped corners), assembled in physical coordinates and solved directly, the feet tied to the
   box's reference DOFs by elimination: one box on the six DOFs of one node, one on four feet
   (x, y, z each), and one on four z-only feet (the plate case, unit DOFs z, rx, ry). The
   package gets what a supplier would deliver: the effective-mass table (frequencies, damping,
   L_n about the reference point) and mass, CG, inertia about the CG; its residual mass, the
   feet's rigid-body transformation and the constrained coupling must reproduce the assembled
   model to 1e-9 with the full modal base.
2. The frame itself: rigid-body motions are in the null space of its stiffness (the kinematics
   convention of ``impmob_uq.equipment.rigid``), cantilever deflections against the closed forms.
3. The rigid mass matrix from mass, CG and inertia (parallel-axis theorem) against the kinetic
   energy of a point cloud; the residual check and every bad input's message.
"""

from __future__ import annotations

import numpy as np
import pytest

from impmob_uq.equipment.effective_mass import Foot, effective_mass_unit, residual_from_rigid
from impmob_uq.equipment.rigid import RigidBody, rigid_mass_matrix, rigid_transformation
from impmob_uq.errors import InputError
from impmob_uq.model import CoupledSystem, Excitation, Source
from impmob_uq.physics.spectral import rms
from impmob_uq.solver import solve
from impmob_uq.spectra import FlatSpectrum
from models import BoxUnit, direct_solve_units, frame_matrices, grillage, modal_carrier

F_HZ = np.geomspace(5.0, 2000.0, 250)
G0 = 9.80665


def _rel(a, b):
    return float(np.abs(np.asarray(a) - np.asarray(b)).max() / np.abs(np.asarray(b)).max())


def _corners(lo, hi):
    return np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])


def _osc(m, p, e, f, xi):
    k = m * (2 * np.pi * f) ** 2
    return (m, p, e, k, 2 * xi * np.sqrt(k * m))


def _table_unit(name, box, **kw):
    """What the supplier delivers for ``box``: its effective-mass table and mass, CG, inertia."""
    f, xi, L = box.table()
    m, cg, J = box.mass_properties()
    return effective_mass_unit(name, f, L, damping_ratio=xi, rigid_body=RigidBody(m, cg, J), reference_m=box.O, **kw)


@pytest.fixture(scope="module")
def grid():
    K, M, X, dof, r = grillage()
    return K, M, X, dof, r


def _carrier(grid, dof_list, labels, directions=("x", "y", "z")):
    K, M, X, dof, r = grid
    cols = [("x", "y", "z").index(d) for d in directions]
    car, (phi, wn, C) = modal_carrier(K, M, dof_list, r[:, cols], labels, directions=directions)
    return car, C


# ------------------------------------------------------------------------- the frame itself
def test_frame_rigid_motions_and_cantilever_deflections():
    # the six rigid-body motions u = u0 + theta x p, rotations theta (the convention of
    # impmob_uq.equipment.rigid) are in the null space of an unsupported skew frame's K (1e-12
    # relative); a 10-element cantilever along x under a tip load P = 10 N: deflection along y
    # P L^3 / (3 E Iz), along z P L^3 / (3 E Iy) with tip rotation ry = -P L^2 / (2 E Iy),
    # axial P L / (E A), twist T L / (G J): exact for cubic elements (1e-10)
    nodes = np.array([[0, 0, 0], [0.3, 0.1, 0.05], [0.5, 0.4, 0.1], [0.2, 0.6, 0.3]])
    K, _ = frame_matrices(nodes, [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)])
    for k in range(6):
        v = np.zeros(K.shape[0])
        for n, p in enumerate(nodes):
            th = np.eye(3)[k - 3] if k >= 3 else np.zeros(3)
            u = (np.eye(3)[k] if k < 3 else np.zeros(3)) + np.cross(th, p)
            v[6 * n:6 * n + 3], v[6 * n + 3:6 * n + 6] = u, th
        assert np.abs(K @ v).max() < 1e-12 * np.abs(K).max()
    L, n_el = 1.0, 10
    E, G, A, Iy, Iz, J = 7.0e10, 2.7e10, 2.0e-4, 2.0e-9, 3.0e-9, 4.0e-9
    K, _ = frame_matrices([(i * L / n_el, 0, 0) for i in range(n_el + 1)], [(i, i + 1) for i in range(n_el)])
    K = K[6:, 6:]
    tip = 6 * (n_el - 1)
    for k, want in ((0, 10 * L / (E * A)), (1, 10 * L**3 / (3 * E * Iz)), (2, 10 * L**3 / (3 * E * Iy)),
                    (3, 10 * L / (G * J))):
        load = np.zeros(K.shape[0])
        load[tip + k] = 10.0
        u = np.linalg.solve(K, load)
        assert u[tip + k] == pytest.approx(want, rel=1e-10)
        if k == 2:
            assert u[tip + 4] == pytest.approx(-10 * L**2 / (2 * E * Iy), rel=1e-10)


# ------------------------------------------------------------------------- rigid mass
def test_rigid_mass_matrix_equals_the_point_cloud_kinetic_energy():
    # 8 unequal point masses: mass, CG and inertia about the CG by their definitions, then the
    # parallel-axis 6 x 6 about a reference point == sum m G^T G of the points (1e-13)
    rng = np.random.default_rng(4)
    pts = rng.uniform(-0.2, 0.3, (8, 3))
    ms = rng.uniform(0.1, 0.6, 8)
    box = BoxUnit([], [0.05, -0.1, 0.2], pts, ms, [])
    m, cg, J = box.mass_properties()
    want = box.blocks()[0]
    got = RigidBody(m, cg, J).mass_matrix(box.O)
    assert _rel(got, want) < 1e-13
    batched = rigid_mass_matrix(np.array([m, 2 * m]), np.array([cg, cg]), np.array([J, 2 * J]), box.O)
    assert _rel(batched[1], 2 * want) < 1e-13
    # the transformation of points: rows = six DOFs of each point, as BoxUnit._g for translations
    T = rigid_transformation(pts[:2], box.O)
    np.testing.assert_allclose(T[0:3], box._g(pts[0]), atol=1e-15)
    np.testing.assert_allclose(T[9:12, 3:], np.eye(3), atol=0)


# ------------------------------------------------------------------------- oracle 1
def _boxes(X):
    # unit A on node 6 (0.2, 0.2, 0): reference point = the node; unit B on four feet (nodes 7,
    # 8, 13, 12 at 0.4-0.6 x 0.2-0.4 m), reference point 5 cm above the mounting plane
    oa = X[6]
    box_a = BoxUnit([], oa, _corners(oa + [-0.05, -0.04, 0.0], oa + [0.05, 0.06, 0.12]),
                    [0.3, 0.2, 0.25, 0.15, 0.3, 0.1, 0.2, 0.25],
                    [_osc(0.2, oa + [0.02, -0.02, 0.08], [0, 0, 1], 150.0, 0.03),
                     _osc(0.15, oa + [0.0, 0.05, 0.05], [1, 0.2, 0], 230.0, 0.04),
                     _osc(0.1, oa + [-0.02, 0.0, 0.09], [0.3, 1, 0.5], 330.0, 0.05)])
    ob = np.array([0.5, 0.3, 0.05])
    box_b = BoxUnit([], ob, _corners([0.42, 0.22, 0.0], [0.58, 0.38, 0.15]),
                    [0.4, 0.3, 0.35, 0.5, 0.3, 0.45, 0.4, 0.35],
                    [_osc(0.5, [0.5, 0.3, 0.12], [0, 0, 1], 95.0, 0.03),
                     _osc(0.3, [0.45, 0.33, 0.14], [1, 0, 0.3], 180.0, 0.04),
                     _osc(0.25, [0.55, 0.26, 0.1], [0, 1, 0], 260.0, 0.03),
                     _osc(0.2, [0.52, 0.35, 0.02], [0.5, -0.5, 1], 420.0, 0.05)])
    return box_a, box_b


def test_six_dof_unit_and_four_foot_unit_equal_the_assembled_frame(grid):
    # oracle 1: unit A on the six DOFs of node 6, unit B on x, y, z of four feet, base input along
    # x, y and z (3 uncorrelated sources), complete modal base (96 modes): every interface
    # acceleration and force, B's reference motion and resultant, and the rms, equal the
    # assembled physical model solved directly to 1e-9 (measured 2e-11)
    K, M, X, dof, r = grid
    box_a, box_b = _boxes(X)
    feet = [7, 8, 13, 12]
    a_dofs = [dof(6, k) for k in range(6)]
    b_dofs = [dof(n, k) for n in feet for k in range(3)]
    bare = [dof(18, 2)]
    labels = ([f"n6.{d}" for d in ("x", "y", "z", "rx", "ry", "rz")] + [f"n{n}.{d}" for n in feet for d in "xyz"]
              + ["n18.z"])
    car, C = _carrier(grid, a_dofs + b_dofs + bare, labels)
    ua = _table_unit("A", box_a, point="n6")
    ub = _table_unit("B", box_b, feet=[Foot(f"f{i + 1}", X[n], ("x", "y", "z"), point=f"n{n}")
                                       for i, n in enumerate(feet)])
    assert ua.interface_dofs == tuple(labels[:6]) and ub.interface_dofs == tuple(labels[6:18])
    assert ub.reference_dofs == ("B.x", "B.y", "B.z", "B.rx", "B.ry", "B.rz")
    # the residual: the rigid mass of box + oscillators (their kinetic energy) minus the
    # oscillators' effective masses m_i t_i t_i^T (1e-12)
    eff = sum(m * np.outer(box_b._t(e, p), box_b._t(e, p)) for m, p, e, _, _ in box_b.osc)
    assert _rel(ub.residual_mass, box_b.blocks()[0][:6, :6] - eff) < 1e-12
    exc = Excitation(tuple(Source("base", d, FlatSpectrum()) for d in ("x", "y", "z")))
    res = solve(CoupledSystem(car, [ua, ub], exc), F_HZ, keep_transfer=True)
    box_a.b, box_a.T = a_dofs, None
    box_b.b = b_dofs
    box_b.T = np.vstack([box_b._g(X[n]) for n in feet])  # feet x, y, z per box motion about O_B
    out = list(range(len(labels)))
    all_dofs = a_dofs + b_dofs + bare
    total = np.zeros((len(F_HZ), len(labels)))
    for s in range(3):
        ref = direct_solve_units(K, M, C, r[:, s], [box_a, box_b], F_HZ)
        assert _rel(res.h_accel[:, out, s], ref["accel"][:, all_dofs]) < 1e-9
        assert _rel(res.h_force[:, out[:18], s], ref["force"][:, all_dofs[:18]]) < 1e-9
        assert _rel(res.h_reference["B"][..., s], ref["ref_accel"][1]) < 1e-9
        ref_f = np.einsum("kd,fk->fd", box_b.T, ref["force"][:, b_dofs])
        h_rf = np.einsum("kd,fk->fd", ub.attachment, res.h_force[:, 6:18, s])
        assert _rel(h_rf, ref_f) < 1e-9
        total += np.abs(ref["accel"][:, all_dofs]) ** 2
    # rms under 1 g^2/Hz per axis: translations in g (|H|^2), rotations in rad/s^2 (|H|^2 g0^2)
    per_g = np.array([G0**2 if lab.split(".")[-1].startswith("r") else 1.0 for lab in labels])
    ch = res.channels
    cols = [ch.index("A", "accel", d) for d in labels[:6]] + [ch.index("B", "accel", d) for d in labels[6:18]]
    cols.append(ch.index(None, "accel", "n18.z"))
    assert _rel(res.grms()[cols], rms(F_HZ, total * per_g, axis=0)) < 1e-9


def test_six_dof_unit_alone_takes_the_fused_kernel_with_the_same_numbers(grid):
    # a table unit on one point (no attachment) is a plain 6 x 6 unit: the fused kernel takes it
    # (PSDs equal the numpy path to 1e-12) and its transfer functions equal the assembled frame
    # under base z to 1e-9 (measured 1e-11)
    from impmob_uq.solver import _fused_ok

    K, M, X, dof, r = grid
    box_a, _ = _boxes(X)
    a_dofs = [dof(6, k) for k in range(6)]
    car, C = _carrier(grid, a_dofs, [f"n6.{d}" for d in ("x", "y", "z", "rx", "ry", "rz")])
    ua = _table_unit("A", box_a, point="n6")
    exc = Excitation(tuple(Source("base", d, FlatSpectrum()) for d in ("x", "y", "z")))
    sysm = CoupledSystem(car, [ua], exc)
    assert _fused_ok(sysm.units)
    assert _rel(solve(sysm, F_HZ).psd, solve(sysm, F_HZ, use_compiled=False).psd) < 1e-12
    res = solve(CoupledSystem(car, [ua], Excitation.base(FlatSpectrum(), "z")), F_HZ, keep_transfer=True)
    box_a.b, box_a.T = a_dofs, None
    ref = direct_solve_units(K, M, C, r[:, 2], [box_a], F_HZ)
    assert _rel(res.h_accel[..., 0], ref["accel"][:, a_dofs]) < 1e-9
    assert _rel(res.h_force[..., 0], ref["force"][:, a_dofs]) < 1e-9


def test_four_z_feet_unit_equals_the_assembled_frame(grid):
    # oracle 1, plate case: unit C on four z-only feet (nodes 6, 8, 13, 11), unit DOFs z, rx, ry
    # (x, y, rz held), base input along z: interface accelerations, foot forces and the reference
    # motion equal the assembled model (box DOFs reduced to z, rx, ry) to 1e-9 (measured 2e-11); the modal channel
    # of each oscillator times |L_n| / sqrt(m_n) is the internal mass's absolute acceleration
    K, M, X, dof, r = grid
    feet = [6, 8, 13, 11]
    oc = np.array([0.4, 0.3, 0.06])
    box = BoxUnit([], oc, _corners([0.25, 0.22, 0.0], [0.55, 0.38, 0.18]), [0.4, 0.5, 0.3, 0.4, 0.35, 0.3, 0.45, 0.5],
                  [_osc(0.6, [0.42, 0.28, 0.15], [0, 0, 1], 120.0, 0.03),
                   _osc(0.3, [0.3, 0.3, 0.1], [0, 0.3, 1], 210.0, 0.04),
                   _osc(0.2, [0.5, 0.35, 0.12], [1, 0, 0], 300.0, 0.05)], dofs=[2, 3, 4])
    labels = [f"n{n}.z" for n in feet] + ["n17.z"]
    z_dofs = [dof(n, 2) for n in feet]
    car, C = _carrier(grid, z_dofs + [dof(17, 2)], labels, directions=("z",))
    uc = _table_unit("C", box, dofs=("z", "rx", "ry"), feet=[Foot(f"f{i}", X[n], ("z",), point=f"n{n}")
                                                           for i, n in enumerate(feet)])
    assert uc.reference_dofs == ("C.z", "C.rx", "C.ry") and uc.attachment.shape == (4, 3)
    res = solve(CoupledSystem(car, [uc], Excitation.base(FlatSpectrum())), F_HZ, keep_transfer=True)
    box.b = z_dofs
    box.T = np.array([box._g(X[n])[2, [2, 3, 4]] for n in feet])  # w = z + rx (y - y0) - ry (x - x0)
    ref = direct_solve_units(K, M, C, r[:, 2], [box], F_HZ)
    assert _rel(res.h_accel[..., 0], ref["accel"][:, z_dofs + [dof(17, 2)]]) < 1e-9
    assert _rel(res.h_force[:, :4, 0], ref["force"][:, z_dofs]) < 1e-9
    assert _rel(res.h_reference["C"][..., 0], ref["ref_accel"][0]) < 1e-9
    # internal mass accelerations: the direct solve's y_i (absolute, R - w^2 z) against the modal channels
    w = 2 * np.pi * F_HZ
    _, _, L = box.table()
    y_abs = ref["modal"][0]  # (F, 3): BoxUnit.modal gives the internal masses' absolute accelerations
    for i, (m, *_rest) in enumerate(box.osc):
        ln = np.linalg.norm(L[i, [2, 3, 4]])
        psd = res.psd[:, res.channels.index("C", "modal", mode=f"f{i + 1}")]
        assert _rel(psd * (ln / np.sqrt(m)) ** 2, np.abs(y_abs[:, i]) ** 2) < 1e-9, i
    assert w.shape == F_HZ.shape


# ------------------------------------------------------------------------- bad input
def _ok_table():
    return dict(frequency_hz=[100.0, 250.0], participation=[[0, 0, 1.0, 0.05, -0.02, 0], [0.6, 0, 0, 0, 0.03, 0]],
                q=20.0, rigid_body=RigidBody(3.0, [0.0, 0.0, 0.05], [0.02, 0.025, 0.03]))


def test_residual_is_computed_and_checked():
    # m_B = M_rigid - sum L^T L: here 3 kg - 1 kg (mode 1, z) - 0.36 kg (mode 2, x) on z and x
    u = effective_mass_unit("U", **_ok_table())
    assert u.residual_mass[2, 2] == pytest.approx(2.0, rel=1e-12) and u.residual_mass[0, 0] == pytest.approx(2.64)
    assert u.total_mass_kg == 3.0 and u.interface_dofs == ("U.x", "U.y", "U.z", "U.rx", "U.ry", "U.rz")
    bad = _ok_table()
    bad["participation"] = [[0, 0, 1.5, 0, 0, 0], [0, 0, 1.2, 0, 0, 0]]  # 2.25 + 1.44 = 3.69 kg > 3 kg in z
    with pytest.raises(InputError, match=r"unit 'U': effective masses exceed the rigid mass: .* eigenvalue -0\.69 "
                                         r"\(direction \{'x': 0\.0, 'y': 0\.0, 'z': 1\.0"):
        effective_mass_unit("U", **bad)
    # a subset of the DOFs: only z, rx, ry are checked and kept
    sub = effective_mass_unit("U", **_ok_table(), dofs=("z", "rx", "ry"))
    assert sub.residual_mass.shape == (3, 3) and sub.participation.shape == (2, 3)
    # sampled masses: clip instead of raise
    mb = residual_from_rigid(np.array([[[1.0]], [[1.0]]]), np.array([[[0.5]], [[1.2]]]), clip=True)
    np.testing.assert_allclose(mb[:, 0, 0], [0.75, 0.0])


@pytest.mark.parametrize("change, message", [
    (dict(rigid_body=None), r"give the rigid mass as one of rigid_body"),
    (dict(q=None), r"give one of damping_ratio or q"),
    (dict(q=[20.0, 30.0, 40.0]), r"unit 'U'.q: 3 values for 2 modes"),
    (dict(frequency_hz=[100.0, -5.0]), r"unit 'U'.frequency_hz: \[100.0, -5.0\]; expected frequencies > 0 Hz"),
    (dict(participation=[[0, 0, 1.0]]), r"unit 'U'.participation: shape \(1, 3\); expected \(2, 6\)"),
    (dict(dofs=("z", "w")), r"unit 'U'.dofs: \['z', 'w'\]; expected a non-empty subset"),
    (dict(rigid_body=None, rigid_mass_matrix=-np.eye(6)), r"rigid_mass_matrix: not positive definite \(smallest "
                                                           r"eigenvalue -1\)"),
])
def test_bad_tables_name_field_value_and_expectation(change, message):
    kw = _ok_table()
    kw.update(change)
    with pytest.raises(InputError, match=message):
        effective_mass_unit("U", **kw)


def test_bad_rigid_bodies_and_feet():
    with pytest.raises(InputError, match=r"mass_kg: -1\.0; expected a finite mass > 0 kg"):
        RigidBody(-1.0, [0, 0, 0], [1, 1, 1])
    with pytest.raises(InputError, match=r"inertia_kg_m2: not positive definite \(smallest eigenvalue -0\.5 kg m\^2\)"):
        RigidBody(1.0, [0, 0, 0], [[1.0, 0, 0], [0, 1.0, 1.5], [0, 1.5, 1.0]])
    with pytest.raises(InputError, match=r"violate I1 \+ I2 >= I3"):
        RigidBody(1.0, [0, 0, 0], [0.1, 0.1, 0.5])
    with pytest.raises(InputError, match=r"inertia_kg_m2: not symmetric"):
        RigidBody(1.0, [0, 0, 0], [[1.0, 0.2, 0], [0, 1.0, 0], [0, 0, 1.0]])
    feet = [Foot("f1", [0, 0]), Foot("f2", [0.2, 0]), Foot("f3", [0.2, 0.0])]
    with pytest.raises(InputError, match=r"feet 'f2' and 'f3': position_m \[0\.2, 0\.0, 0\.0\] and "
                                         r"\[0\.2, 0\.0, 0\.0\] "
                                         r"coincide"):
        effective_mass_unit("U", **_ok_table(), feet=feet)
    in_line = [Foot("f1", [0, 0], ("z",)), Foot("f2", [0.2, 0], ("z",)), Foot("f3", [0.4, 0.0], ("z",))]
    with pytest.raises(InputError, match=r"feet \['f1', 'f2', 'f3'\] .* do not determine the unit DOFs \['z', 'rx', "
                                         r"'ry'\]"):
        effective_mass_unit("U", **_ok_table(), feet=in_line, dofs=("z", "rx", "ry"))
    with pytest.raises(InputError, match=r"feet: names \['f1', 'f1'\] repeat"):
        effective_mass_unit("U", **_ok_table(), feet=[Foot("f1", [0, 0]), Foot("f1", [1, 0])])


# ------------------------------------------------------------------------- files
def test_effective_mass_table_files_round_trip_and_bad_files(tmp_path):
    from impmob_uq.io.equipment_files import EffectiveMassTable, read_effective_mass_table, write_effective_mass_table

    tab = EffectiveMassTable(np.array([120.0, 340.5]),
                             np.array([[0, 0, 1.1, 0.05, -0.02, 0], [0.4, 0.1, 0, 0, 0.03, 0]]),
                             np.array([0.025, 0.03]), ("bend", "rock"))
    for name in ("t.csv", "t.npz"):
        back = read_effective_mass_table(write_effective_mass_table(tmp_path / name, tab, "synthetic: test"))
        np.testing.assert_array_equal(back.participation, tab.participation)
        np.testing.assert_array_equal(back.damping_ratio, tab.damping_ratio)
        assert back.mode_labels == ("bend", "rock")
    csv = tmp_path / "z.csv"
    csv.write_text("# provenance: synthetic: test\nfrequency_hz,participation_z,q\n100,1.0,20\n250,0.5,25\n")
    z = read_effective_mass_table(csv)  # missing columns are zero, q -> 1/(2Q)
    np.testing.assert_array_equal(z.participation[:, [0, 1, 3, 4, 5]], 0.0)
    np.testing.assert_allclose(z.damping_ratio, [0.025, 0.02])
    for text, message in [
        ("participation_z\n1.0\n", r"z.csv: columns \['participation_z'\]; expected frequency_hz"),
        ("frequency_hz,participation_w\n100,1\n", r"unknown \['participation_w'\]"),
        ("frequency_hz,participation_z\n100,abc\n", r"row 1, column 'participation_z': 'abc' is blank or not a number"),
        ("frequency_hz,participation_z,q,damping\n100,1,20,0.02\n", r"both q and damping"),
        ("frequency_hz,participation_z,q\n100,1,-20\n", r"q -20\.0; expected values > 0"),
        ("frequency_hz,participation_z\n-100,1\n", r"frequency_hz -100\.0 in mode 1; expected finite frequencies > 0"),
    ]:
        csv.write_text(text)
        with pytest.raises(InputError, match=message):
            read_effective_mass_table(csv)


# ------------------------------------------------------------------------- study files
STUDY = """
[study]
name = "emt"

[frequency]
min_hz = 20.0
max_hz = 2000.0
points = 150

[carrier]
kind = "plate"
length_x_m = 0.8
length_y_m = 0.6
mass_kg = 8.0
first_frequency_hz = 150.0
damping = 0.02

[[units]]
name = "BOX"
kind = "effective_mass_table"
mass_kg = 3.0
cg_m = [0.4, 0.3, 0.08]
inertia_kg_m2 = [0.012, 0.010, 0.015]
reference_m = [0.4, 0.3, 0.0]
q = 20
MODES
[[units.feet]]
name = "f1"
position_m = [0.32, 0.24]
[[units.feet]]
name = "f2"
position_m = [0.48, 0.24]
[[units.feet]]
name = "f3"
position_m = [0.48, 0.36]
[[units.feet]]
name = "f4"
position_m = [0.32, 0.36]

[[units]]
name = "ONE"
kind = "effective_mass_table"
position_m = [0.65, 0.45]
rigid_mass_matrix = [[1.0, 0, 0, 0, 0, 0], [0, 1.0, 0, 0, 0, 0], [0, 0, 1.0, 0, 0, 0],
                     [0, 0, 0, 0.01, 0, 0], [0, 0, 0, 0, 0.01, 0], [0, 0, 0, 0, 0, 0.01]]
damping = 0.03
modes = [{ frequency_hz = 500.0, participation = [0, 0, 0.8, 0, 0, 0] }]

[[units]]
name = "M"
position_m = [0.15, 0.15]
total_mass_kg = 1.0
modes = [[400.0, 0.5]]
q = 20

[excitation]
spec = [[20, 0.01], [2000, 0.01]]

[sampling]
seed = 1
[sampling.monte_carlo]
n = 8

[[parameters]]
name = "f1"
target = "unit:BOX.frequency[1]"
distribution = { dist = "uniform", low = 0.9, high = 1.1 }
"""
INLINE = """modes = [
  { frequency_hz = 310.0, participation = [0.0, 0.0, 1.2, 0.05, -0.04, 0.0] },
  { frequency_hz = 720.0, participation = [0.0, 0.0, 0.6, -0.02, 0.03, 0.0], q = 15, label = "m2" },
]"""


def _study(tmp_path, text, name="emt.toml"):
    from impmob_uq.study.config import load_study

    path = tmp_path / name
    path.write_text(text)
    return load_study(path)


def test_study_file_units_on_feet_and_on_one_point_equal_the_api(tmp_path):
    # a plate with a 4-foot table unit (z-only feet, unit DOFs z, rx, ry), a one-point table unit
    # and a modes unit: the study file builds the units the Python API builds (same numbers to
    # 1e-12); the same table as a CSV file gives the same unit
    from impmob_uq.equipment.effective_mass import EffectiveMassUnit

    s = _study(tmp_path, STUDY.replace("MODES", INLINE))
    box, one, m = s.system.units
    assert isinstance(box, EffectiveMassUnit) and box.interface_dofs == ("BOX.f1.z", "BOX.f2.z", "BOX.f3.z", "BOX.f4.z")
    assert box.reference_dofs == ("BOX.z", "BOX.rx", "BOX.ry") and box.mode_labels == ("f1", "m2")
    assert one.interface_dofs == ("ONE.z",) and one.residual_mass[0, 0] == pytest.approx(1.0 - 0.64)
    assert s.system.carrier.dof_labels == ("BOX.f1.z", "BOX.f2.z", "BOX.f3.z", "BOX.f4.z", "ONE.z", "M.z")
    api = effective_mass_unit("BOX", [310.0, 720.0], [[0, 0, 1.2, 0.05, -0.04, 0], [0, 0, 0.6, -0.02, 0.03, 0]],
                              q=[20.0, 15.0], rigid_body=RigidBody(3.0, [0.4, 0.3, 0.08], [0.012, 0.010, 0.015]),
                              reference_m=[0.4, 0.3, 0.0], dofs=("z", "rx", "ry"),
                              feet=[Foot(f"f{i + 1}", p, ("z",)) for i, p in
                                    enumerate([[0.32, 0.24], [0.48, 0.24], [0.48, 0.36], [0.32, 0.36]])],
                              mode_labels=("f1", "m2"))
    np.testing.assert_allclose(box.attachment, api.attachment, rtol=0, atol=1e-15)
    np.testing.assert_allclose(box.residual_mass, api.residual_mass, rtol=1e-14, atol=1e-16)
    ref = solve(CoupledSystem(s.system.carrier, [api, one, m], s.system.excitation), s.f_hz)
    got = solve(s.system, s.f_hz)
    assert _rel(got.psd, ref.psd) < 1e-12
    from impmob_uq.io.equipment_files import EffectiveMassTable, write_effective_mass_table

    write_effective_mass_table(tmp_path / "box.csv", EffectiveMassTable(
        np.array([310.0, 720.0]), np.array([[0, 0, 1.2, 0.05, -0.04, 0], [0, 0, 0.6, -0.02, 0.03, 0]]),
        np.array([0.025, 1 / 30]), ("f1", "m2")), "synthetic: test")
    s2 = _study(tmp_path, STUDY.replace("MODES", 'modes_file = "box.csv"').replace("q = 20\n", "", 1), "emt2.toml")
    assert _rel(solve(s2.system, s2.f_hz).psd, got.psd) < 1e-12


@pytest.mark.parametrize("edit, key, fragment", [
    (("participation = [0.0, 0.0, 1.2,", "participation = [0.0, 0.0, 1.7,"), "units[0]",
     "effective masses exceed the rigid mass"),
    (('name = "f1"\nposition_m = [0.32, 0.24]', 'name = "f1"\nposition_m = [0.32, 0.24]\ndofs = ["x", "z"]'),
     "units[0].feet[0].dofs", "a plate carrier has out-of-plane DOFs only"),
    (("position_m = [0.48, 0.36]", "position_m = [0.32, 0.24]"), "units[0]", "coincide"),
    (("inertia_kg_m2 = [0.012, 0.010, 0.015]", "inertia_kg_m2 = [0.012, 0.010, 0.05]"), "units[0].inertia_kg_m2",
     "violate I1 + I2 >= I3"),
    (("inertia_kg_m2 = [0.012, 0.010, 0.015]\n", ""), "units[0].inertia_kg_m2", "missing"),
    (("mass_kg = 3.0\n", "mass_kg = 3.0\ntotal_mass_kg = 3.0\n"), "units[0].total_mass_kg",
     "not used by a unit of kind 'effective_mass_table'"),
    (('total_mass_kg = 1.0\nmodes = [[400.0, 0.5]]', 'total_mass_kg = 1.0\nmodes = [[400.0, 0.5]]\nmass_kg = 2.0'),
     "units[2].mass_kg", "not used by a unit of kind 'modes'"),
    (("reference_m = [0.4, 0.3, 0.0]\n", ""), "units[0].reference_m", "missing"),
    (("q = 20\n", ""), "units[0]", "missing damping"),
    (("participation = [0, 0, 0.8, 0, 0, 0]", "participation = [0, 0, 0.8]"), "units[1].modes[0].participation",
     "3 value(s); expected 6"),
    (('position_m = [0.65, 0.45]\n', 'position_m = [0.65, 0.45]\ndofs = ["z", "rx"]\n'), "units[1].dofs",
     "a unit on one point has ['z']"),
])
def test_study_file_bad_units_give_one_clear_problem(tmp_path, edit, key, fragment):
    from impmob_uq.study.config import StudyError

    text = STUDY.replace("MODES", INLINE)
    assert edit[0] in text
    with pytest.raises(StudyError) as info:
        _study(tmp_path, text.replace(edit[0], edit[1], 1))
    hits = [p for p in info.value.problems if p.startswith(f"{key}:") and fragment in p]
    assert hits, info.value.problems


# ------------------------------------------------------------------------- uncertain parameters
def test_uq_targets_of_table_units_keep_the_rigid_mass_and_refuse_what_a_unit_lacks(tmp_path):
    # per sample the residual takes up every change: m_B + sum L^T L equals the (sampled) rigid
    # mass over the unit DOFs, which is RigidBody(mass, CG, inertia).mass_matrix(O) computed
    # independently for the sampled values (1e-12)
    from impmob_uq.uq.apply import apply_samples, bind

    from test_equipment_units import WrappedUnit

    s = _study(tmp_path, STUDY.replace("MODES", INLINE))
    box0 = s.system.units[0]
    targets = ["unit:BOX.mass_z[1]", "unit:BOX.cg_z", "unit:BOX.rigid_mass", "unit:BOX.inertia_xx", "unit:ONE.mass[1]"]
    modes = ["factor", "value", "factor", "value", "factor"]
    b = bind(s.system, [f"p{i}" for i in range(5)], targets, modes)
    v = np.array([[1.3, 0.10, 1.0, 0.02, 1.2], [0.8, 0.05, 1.2, 0.012, 0.9]])
    batch, _ = apply_samples(s.system, b, v)
    box, one = batch.units[0], batch.units[1]
    np.testing.assert_allclose(box.participation[:, 0, 0], 1.2 * np.sqrt(v[:, 0]), rtol=1e-14)
    np.testing.assert_allclose(box.participation[:, 1], np.broadcast_to(box0.participation[1], (2, 3)), rtol=0)
    for i in range(2):
        j = np.diag([v[i, 3], 0.010, 0.015])
        want = RigidBody(3.0 * v[i, 2], [0.4, 0.3, v[i, 1]], j * v[i, 2]).mass_matrix([0.4, 0.3, 0.0])[
            np.ix_([2, 3, 4], [2, 3, 4])]
        got = box.residual_mass[i] + box.participation[i].T @ box.participation[i]
        assert _rel(got, want) < 1e-12
    # the 6 x 6 unit ONE: rigid 1 kg in z; effective mass x 1.2 -> m_B = 1 - 0.64 x 1.2
    np.testing.assert_allclose(one.residual_mass[:, 0, 0], 1.0 - 0.64 * v[:, 4], rtol=1e-12)
    for target, message in [
        ("unit:ONE.cg_x", r"unit 'ONE' gives its rigid mass as a 6 x 6 matrix; cg_x needs mass_kg"),
        ("unit:M.inertia", r"unit 'M' has no rigid-body data; inertia needs a unit of kind 'effective_mass_table'"),
        ("unit:M.mass_rx[1]", r"unit 'M': no unit DOF along 'rx'; its DOFs are \['M.z'\]"),
    ]:
        with pytest.raises(InputError, match=message):
            bind(s.system, ["p"], [target], ["factor"])
    duck = CoupledSystem(s.system.carrier, [s.system.units[0], s.system.units[1], WrappedUnit(s.system.units[2])],
                         s.system.excitation)
    with pytest.raises(InputError, match=r"unit 'M' is a WrappedUnit \(no modal data\); it takes no parameter targets"):
        bind(duck, ["p"], ["unit:M.frequency[1]"], ["factor"])
    # a non-modal unit passes through the batch unchanged
    out, _ = apply_samples(duck, bind(duck, ["p"], ["unit:BOX.frequency[1]"], ["factor"]), np.array([[1.1], [0.9]]))
    assert out.units[2] is duck.units[2]
    np.testing.assert_allclose(out.units[0].natural_frequency_hz[:, 0], [341.0, 279.0])


def test_the_docs_example_unit_loads(tmp_path):
    # the [[units]] example of docs/study_file_units.md, on the plate of STUDY, reads as written
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "study_file_units.md").read_text()
    block = doc.split("```toml\n")[1].split("```")[0]
    head = STUDY.split("[[units]]")[0]
    tail = "[excitation]" + STUDY.split("[excitation]")[1].replace("unit:BOX.frequency[1]", "unit:BOX.frequency[2]")
    s = _study(tmp_path, head + block + "\n" + tail)
    (box,) = s.system.units
    assert box.interface_dofs == ("BOX.f1.z", "BOX.f2.z", "BOX.f3.z", "BOX.f4.z") and box.n_modes == 2
    np.testing.assert_allclose(box.damping_ratio, [0.025, 1 / 30])
