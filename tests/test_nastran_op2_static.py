"""Static compliance (Eq. 20) of an OP2 carrier from a SOL 101 OP2 of unit loads (issue #14).

The base-held space truss of test_nastran_op2.py (mm-N-t, GRID 5 in a rotated CD frame) is solved
directly here: K_ff^-1 is the oracle for G, and (K_ff - omega^2 M_ff)^-1 for the interface
receptance of a carrier truncated to a few modes plus the residual of the rest. The OP2 files
are written with pyNastran (the NX plate OP2 as the header template), loads and displacements in
the GRIDs' CD frames as Nastran writes OLOAD and OUGV1.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pyNastran")

from test_nastran_op2 import PLATE_OP2, _frame_axes, truss_files  # noqa: E402, F401  (fixture)

from impmob_uq.errors import InputError  # noqa: E402
from impmob_uq.fe.nastran_op2 import carrier_from_op2, read_op2_static_compliance  # noqa: E402
from impmob_uq.io.nastran import pynastran, quiet  # noqa: E402
from impmob_uq.physics.mobility import modal_receptance  # noqa: E402

IFACE = {"T4": (4, ("x", "y", "z")), "T5": (5, ("x", "y", "z"))}
FREE_GRIDS = (4, 5, 6)  # the truss's free DOFs 9..17 are GRIDs 4, 5, 6 x y z


def _write_static_op2(path, loads_basic, k, m):
    """SOL 101 OP2: one subcase per column of ``loads_basic`` (9 free DOFs, basic, N), with the
    displacements K_ff^-1 f at GRIDs 4, 5, 6 and the loads, both in the CD frames (GRID 5's)."""
    op2 = pynastran("op2.op2")
    oug = pynastran("op2.tables.oug.oug_displacements")
    opg = pynastran("op2.tables.opg_appliedLoads.opg_load_vector")
    t5 = _frame_axes()
    kff = k[9:, 9:]
    ng = np.array([[g, 1] for g in FREE_GRIDS], dtype=np.int32)
    with quiet():
        res = op2.read_op2(str(PLATE_OP2), debug=None)
        res.op2_results.strain_energy.cquad4_strain_energy = {}
        res.eigenvectors = {}
        for j, f in enumerate(loads_basic.T, start=1):
            u = np.linalg.solve(kff, f).reshape(3, 3)
            fl = f.reshape(3, 3).copy()
            u[1], fl[1] = t5 @ u[1], t5 @ fl[1]  # v_local = T v_basic at GRID 5
            d = np.zeros((1, 3, 6), dtype=np.float32)
            d[0, :, :3] = u
            lv = np.zeros((1, 3, 6), dtype=np.float32)
            lv[0, :, :3] = fl
            res.displacements[j] = oug.RealDisplacementArray.add_static_case("OUGV1", ng, d, j, is_msc=False)
            res.load_vectors[j] = opg.RealLoadVectorArray.add_static_case("OPG1", ng, lv, j, is_msc=False)
        res.write_op2(str(path), post=-1, endian=b"<", nastran_format="nx")
    return path


def _interface_loads(seed=3):
    """Six load cases on the six interface DOFs (GRIDs 4, 5; zero on GRID 6): not unit loads
    and not one DOF each, so that G = U F^+ is exercised in general."""
    rng = np.random.default_rng(seed)
    f = np.zeros((9, 6))
    f[:6] = rng.normal(size=(6, 6)) * 10.0 + 40.0 * np.eye(6)
    return f


def test_compliance_from_a_sol101_op2_is_kff_inverse(truss_files, tmp_path):  # noqa: F811
    """G read back equals (K_ff^-1) at GRIDs 4 and 5 (basic x y z), mm/N -> m/N (1e-3), to float32
    rounding (2e-6 relative)."""
    t = truss_files
    path = _write_static_op2(tmp_path / "loads.op2", _interface_loads(), t.k, t.m)
    g, notes = read_op2_static_compliance(path, IFACE, units="mm-N-t", bdf_path=t.bdf)
    expect = np.linalg.inv(t.k[9:, 9:])[:6, :6] * 1e-3
    np.testing.assert_allclose(g, expect, atol=2e-6 * np.abs(expect).max())
    assert "6 SOL 101 subcases" in notes[0]
    # a z-only interface reads the z-z block from the same file: loads on x and y are then stray
    with pytest.raises(InputError, match=r"subcase 1 loads GRID 4 x .*not an interface DOF"):
        read_op2_static_compliance(path, {"T4": (4, ("z",))}, units="mm-N-t", bdf_path=t.bdf)


def test_truncated_op2_carrier_with_residual_matches_the_direct_receptance(truss_files, tmp_path):  # noqa: F811
    """Carrier from the truss OP2 cut to the modes below 1.1 x the third (3 of 9) plus the residual of
    Eq. 20 from the SOL 101 OP2: its undamped interface receptance sum phi phi^T / (w_n^2 - w^2) + G_res
    against the assembled (K_ff - w^2 M_ff)^-1 at GRIDs 4, 5, at 0.2, 0.5 and 0.8 x the first mode.
    The residual is exact at w = 0 and leaves an error of order (w / w_4)^2 times the truncated
    modes' share (measured 2.4e-3 of the largest entry at most); without it the whole static
    flexibility of the six truncated modes is missing (measured 10 %)."""
    t = truss_files
    f_n = np.sqrt(t.lam) / (2 * np.pi)
    fmax = 1.1 * f_n[2]
    loads = np.zeros((9, 6))
    loads[:6, :6] = np.eye(6)
    static = _write_static_op2(tmp_path / "unit.op2", loads, t.k, t.m)
    kw = dict(units="mm-N-t", mass_kg=7.2, bdf_path=t.bdf, max_frequency_hz=fmax)
    with_res, report = carrier_from_op2(t.op2, IFACE, static_op2=static, **kw)
    without, _ = carrier_from_op2(t.op2, IFACE, **kw)
    assert with_res.n_modes == 3 and without.residual_compliance() is None
    assert any("SOL 101" in n for n in report.notes)
    kff, mff = t.k[9:, 9:] / 1e-3, t.m[9:, 9:] * 1e3  # SI: N/m, kg
    errs = {}
    for f in (0.2 * f_n[0], 0.5 * f_n[0], 0.8 * f_n[0]):
        w = 2 * np.pi * f
        exact = np.linalg.inv(kff - w**2 * mff)[:6, :6]
        for name, car in (("with", with_res), ("without", without)):
            h = modal_receptance(np.array([w]), car.natural_frequency_hz, np.zeros(car.n_modes))[0]
            approx = (car.mode_shapes.T * h) @ car.mode_shapes
            if car.residual_compliance() is not None:
                approx = approx + car.residual_compliance()
            e = np.abs(approx - exact).max() / np.abs(exact).max()
            errs[name] = max(errs.get(name, 0.0), e)
    assert errs["with"] < 5e-3, errs
    assert errs["without"] > 0.05, errs


def test_static_op2_bad_input_names_the_request(truss_files, tmp_path):  # noqa: F811
    t = truss_files
    # three subcases for six interface DOFs: the loads cannot span them
    loads = np.zeros((9, 3))
    loads[[0, 1, 2], [0, 1, 2]] = 1.0
    few = _write_static_op2(tmp_path / "few.op2", loads, t.k, t.m)
    with pytest.raises(InputError, match=r"3 subcases' loads do not span the 6 interface DOFs.*5\.x"):
        read_op2_static_compliance(few, IFACE, units="mm-N-t", bdf_path=t.bdf)
    # an OP2 of modes (no static displacements/loads) names OLOAD
    with pytest.raises(InputError, match=r"OLOAD\(PLOT\) = ALL|DISP\(PLOT\) = ALL"):
        read_op2_static_compliance(t.op2, IFACE, units="mm-N-t", bdf_path=t.bdf)
    # a load off the interface (GRID 6)
    stray = np.zeros((9, 6))
    stray[:6, :6] = np.eye(6)
    stray[8, 0] = 1.0
    bad = _write_static_op2(tmp_path / "stray.op2", stray, t.k, t.m)
    with pytest.raises(InputError, match=r"loads GRID 6 z"):
        read_op2_static_compliance(bad, IFACE, units="mm-N-t", bdf_path=t.bdf)


def test_study_file_static_op2_key(truss_files, tmp_path):  # noqa: F811
    """[carrier] kind = "nastran_op2" with static_op2 (and bdf for the CD frames): the study's carrier
    holds G = (K_ff^-1)_zz at GRID 4 (m/N) and the residual of the modes above max_frequency_hz;
    a missing file and a calculix carrier with the key are problems naming carrier.static_op2."""
    from test_carrier_cache import STUDY

    from impmob_uq.study.config import load_study, validate_study

    t = truss_files
    loads = np.zeros((9, 1))
    loads[2, 0] = 1.0  # GRID 4 z
    _write_static_op2(tmp_path / "unit.op2", loads, t.k, t.m)
    for name, src in (("truss.op2", t.op2), ("truss.bdf", t.bdf)):
        (tmp_path / name).write_bytes(src.read_bytes())
    text = (STUDY.replace('kind = "calculix"', 'kind = "nastran_op2"\nunits = "mm-N-t"\nmass_kg = 7.2\n'
                          'static_op2 = "unit.op2"\nbdf = "truss.bdf"')
            .replace('deck = "cantilever.inp"', 'deck = "truss.op2"').replace('cache_dir = "cache"\n', "")
            .replace("position_m = [1.0, 0.0, 0.0]", "node = 4"))
    path = tmp_path / "truss.toml"
    path.write_text(text)
    car = load_study(path).system.carrier
    g_zz = np.linalg.inv(t.k[9:, 9:])[2, 2] * 1e-3
    assert car.static_compliance[0, 0] == pytest.approx(g_zz, rel=2e-6)
    assert car.n_modes == 7  # modes below 3 x 150 Hz: 97.5 ... 380.3 Hz of the truss's 9 (to 549.6 Hz)
    phi = car.mode_shapes[:, 0]
    w2 = (2 * np.pi * car.natural_frequency_hz) ** 2
    assert car.residual_compliance()[0, 0] == pytest.approx(g_zz - np.sum(phi**2 / w2), rel=1e-6)
    path.write_text(text.replace('static_op2 = "unit.op2"', 'static_op2 = "none.op2"'))
    assert any(p.startswith("carrier.static_op2: Nastran SOL 101 OP2 file 'none.op2' not found")
               for p in validate_study(path))
