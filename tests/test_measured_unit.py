"""Measured apparent mass: the unit, its interpolation, the CSV and UFF 58 readers (issue 11, oracle 3).

The oracle is a known modal unit (Eq. 16 in closed form): its exact apparent mass, sampled on a
"measured" grid, must give the modal unit's coupled response; with 1 % noise the difference is
bounded by the closed-form sensitivity of the one-DOF coupling (derived in the test).
"""

from __future__ import annotations

import sys

import numpy as np
import pytest
from models import beam_carrier

from impmob_uq.equipment.measured import FrfMatrix, MeasuredUnit, interpolate_log_frequency
from impmob_uq.errors import InputError
from impmob_uq.model import CoupledSystem, EquipmentUnit, Excitation
from impmob_uq.physics.impedance import apparent_mass
from impmob_uq.solver import solve
from impmob_uq.spectra import FlatSpectrum

FN = np.array([120.0, 310.0, 780.0])  # Hz
MEFF = np.array([4.0, 2.0, 1.0])  # kg
XI = np.array([0.02, 0.03, 0.025])
MB = 1.5  # kg
SIGMA = 0.01  # the 1 % noise of oracle 3


def modal_unit(dof="d10"):
    return EquipmentUnit("BOX", (dof,), FN, XI, np.sqrt(MEFF)[:, None], np.array([[MB]]), total_mass_kg=8.5)


def exact(f_hz, unit=None):
    u = modal_unit() if unit is None else unit
    return apparent_mass(2 * np.pi * np.asarray(f_hz), u.natural_frequency_hz, u.damping_ratio, u.participation,
                         u.residual_mass)


def noisy(m, seed=7):
    """1 % complex multiplicative noise, |eps| Rayleigh with E|eps|^2 = SIGMA^2 (fixed seed)."""
    rng = np.random.default_rng(seed)
    eps = SIGMA * (rng.normal(size=m.shape) + 1j * rng.normal(size=m.shape)) / np.sqrt(2)
    return m * (1 + eps), eps


# --------------------------------------------------------------------------- interpolation
def test_interpolation_is_exact_at_the_measured_points_and_linear_in_log_f():
    f = np.array([10.0, 100.0, 1000.0])
    v = np.array([1.0 + 2j, 3.0 - 1j, -2.0 + 0j])
    got = interpolate_log_frequency(f, v, np.array([10.0, 100.0, 1000.0, np.sqrt(10 * 100), 10 ** 2.75]))
    # nodes exactly; the geometric midpoint is the mean; 10^2.75 is 3/4 of the way from 100 to 1000
    assert got[:3] == pytest.approx(v, abs=0)
    assert got[3] == pytest.approx(2.0 + 0.5j, rel=1e-14)
    assert got[4] == pytest.approx(0.25 * v[1] + 0.75 * v[2], rel=1e-13)


@pytest.mark.parametrize("step", [0.01, 0.002])
def test_interpolation_error_on_a_resonance_stays_below_the_stated_bound(step):
    """Between measured points the error is at most about (Q df/f)^2 of the peak (measured.py:
    h^2/8 times the curvature of a resonance of half-power width f_n/Q); Q = 25 here."""
    u = EquipmentUnit("U", ("d",), [300.0], [0.02], [[2.0]], [[0.5]])
    q = 1 / (2 * 0.02)
    f_meas = np.exp(np.arange(np.log(100.0), np.log(1000.0), step))
    mid = np.sqrt(f_meas[1:] * f_meas[:-1])
    unit = MeasuredUnit("U", ("d",), f_meas, exact(f_meas, u))
    err = np.abs(unit.apparent_mass_matrix(2 * np.pi * mid)[:, 0, 0] - exact(mid, u)[:, 0, 0])
    peak = np.max(np.abs(exact(f_meas, u)))
    bound = (q * step) ** 2
    assert np.max(err) / peak <= bound  # observed 0.057 (bound 0.0625) and 0.00249 (bound 0.0025)
    assert unit.resolution == pytest.approx(np.expm1(step), rel=1e-9)


def test_a_grid_outside_the_measured_band_names_both_bands():
    unit = MeasuredUnit("BOX", ("d10",), [20.0, 50.0, 2000.0], np.ones(3))
    unit.apparent_mass_matrix(2 * np.pi * np.array([20.0, 2000.0]))  # the edges are inside
    with pytest.raises(InputError, match=r"10-2000 Hz leaves the measured band 20-2000 Hz"):
        unit.apparent_mass_matrix(2 * np.pi * np.array([10.0, 2000.0]))
    with pytest.raises(InputError, match=r"measured band 20-2000 Hz"):
        unit.apparent_mass_matrix(2 * np.pi * np.array([100.0, 2001.0]))


@pytest.mark.parametrize("f, match", [
    ([10.0, 10.0, 20.0], r"frequency 1 \(10.0 Hz\) does not follow frequency 0"),
    ([10.0, 30.0, 20.0], r"strictly increasing"),
    ([10.0, np.nan, 20.0], r"frequency 1 is missing"),
    ([0.0, 10.0, 20.0], r"expected frequencies > 0 Hz"),
])
def test_bad_measured_frequencies_are_refused(f, match):
    with pytest.raises(InputError, match=match):
        MeasuredUnit("BOX", ("d10",), f, np.ones(3))


def test_shape_and_protocol():
    unit = MeasuredUnit("BOX", ("a", "b"), [10.0, 20.0], np.ones((2, 2, 2)))
    assert (unit.n_modes, unit.mode_labels, unit.batch_shape, unit.attachment) == (0, (), (), None)
    assert unit.reference_dofs == ("a", "b")
    assert unit.apparent_mass_matrix(2 * np.pi * np.array([15.0])).shape == (1, 2, 2)
    with pytest.raises(InputError, match=r"expected \(2, 2, 2\)"):
        MeasuredUnit("BOX", ("a", "b"), [10.0, 20.0], np.ones((2, 3, 3)))


def test_an_accelerance_is_inverted_into_the_apparent_mass():
    f = np.geomspace(20, 2000, 50)
    m = exact(f, EquipmentUnit("U", ("x", "z"), FN, XI, np.column_stack([np.sqrt(MEFF), [0.3, -0.2, 0.1]]),
                               np.diag([MB, 2.0])))
    acc = FrfMatrix(f, np.linalg.inv(m), ("x", "z"), "accelerance", "test")
    got = MeasuredUnit.from_frf("U", acc, ("U.x", "U.z"))
    assert np.max(np.abs(got.apparent_mass - m)) / np.max(np.abs(m)) < 1e-12
    # a sub-block of an accelerance is taken after the inversion (the other DOF held fixed)
    sub = MeasuredUnit.from_frf("U", acc, ("U.z",), file_dofs=("z",))
    assert np.max(np.abs(sub.apparent_mass[:, 0, 0] - m[:, 1, 1])) / np.max(np.abs(m)) < 1e-12


# --------------------------------------------------------------------------- oracle 3: coupled response
def _system(unit):
    car, _ = beam_carrier([4, 10, 16])
    return CoupledSystem(car, (unit,), Excitation.base(FlatSpectrum(1.0)))


def test_a_measured_unit_from_the_exact_frf_gives_the_modal_units_response():
    """No noise, study grid = measured grid: the two solves differ by rounding only (1e-10)."""
    f = np.geomspace(20, 2000, 800)
    meas = MeasuredUnit("BOX", ("d10",), f, exact(f), source="exact modal FRF")
    a = solve(_system(modal_unit()), f, keep_transfer=True, include_modal=False)
    b = solve(_system(meas), f, keep_transfer=True, include_modal=False)
    assert a.channels.names == b.channels.names
    assert np.max(np.abs(b.h_accel - a.h_accel)) / np.max(np.abs(a.h_accel)) < 1e-10
    assert np.max(np.abs(b.psd - a.psd) / np.abs(a.psd).max(axis=0)) < 1e-10


def test_a_measured_unit_with_one_percent_noise_stays_within_the_noise_bound():
    """One interface DOF: H_U = A0 / (1 + M A_c) (Eqs. 25-27), so M -> M (1 + eps) gives
    H_U' / H_U = 1 / (1 + S eps) with S = M A_c / (1 + M A_c) and H_F' / H_F = (1 + eps) / (1 + S eps):
    |dH_U / H_U| <= |S||eps| / (1 - |S||eps|) and |dH_F / H_F| <= |eps||1 - S| / (1 - |S||eps|),
    exactly, at every frequency. |eps| is Rayleigh with rms 1 % and is below 4.5 % except with
    probability exp(-20) per point, so the bound is checked with |eps| = 4.5 %; the actual draw
    (fixed seed) is also checked with its own |eps| to 1e-9."""
    f = np.geomspace(20, 2000, 800)
    m = exact(f)
    m_noisy, eps = noisy(m)
    base = _system(modal_unit())
    a = solve(base, f, keep_transfer=True, include_modal=False)
    b = solve(_system(MeasuredUnit("BOX", ("d10",), f, m_noisy)), f, keep_transfer=True, include_modal=False)
    i = base.carrier.dof_index("d10")
    # S from the exact model: M A_c = M H_F-free form; H_F = M A0 / (1 + M A_c) gives M A_c = M A0 / H_F - 1
    hu, hf = a.h_accel[:, i, 0], a.h_force[:, i, 0]
    a0 = a.h_free[:, i, 0]
    ma = m[:, 0, 0] * a0 / hf - 1.0
    s = ma / (1.0 + ma)
    du = np.abs(b.h_accel[:, i, 0] - hu) / np.abs(hu)
    dfo = np.abs(b.h_force[:, i, 0] - hf) / np.abs(hf)
    e = np.abs(eps[:, 0, 0])
    assert e.max() < 4.5 * SIGMA
    assert np.all(du <= np.abs(s) * e / (1 - np.abs(s) * e) * (1 + 1e-9) + 1e-12)
    assert np.all(dfo <= e * np.abs(1 - s) / (1 - np.abs(s) * e) * (1 + 1e-9) + 1e-12)
    big = 4.5 * SIGMA
    assert np.all(du <= np.abs(s) * big / (1 - np.abs(s) * big))
    # the rms of the interface acceleration moves by far less than the 1 % noise (the noise averages out)
    ch = a.channels.index("BOX", "accel", "d10")
    assert abs(b.grms()[ch] / a.grms()[ch] - 1) < SIGMA


# --------------------------------------------------------------------------- readers
def _frf3(f):
    u = EquipmentUnit("U", ("x", "z", "ry"), FN, XI,
                      np.column_stack([np.sqrt(MEFF), [0.3, -0.2, 0.1], [0.05, 0.02, -0.01]]),
                      np.diag([MB, 2.0, 0.01]))
    return FrfMatrix(f, exact(f, u), ("x", "z", "ry"), "apparent_mass", "synthetic")


def test_uff58_written_by_pyuff_reads_back_the_same_numbers(tmp_path):
    pytest.importorskip("pyuff")
    from impmob_uq.io.frf_files import read_frf_uff, write_frf_uff

    f = np.geomspace(20, 2000, 400)
    frf = _frf3(f)
    back = read_frf_uff(write_frf_uff(tmp_path / "box.uff", frf))
    assert back.dofs == ("x", "z", "ry") and back.quantity == "apparent_mass"
    assert np.array_equal(back.frequency_hz, f) and np.array_equal(back.values, frf.values)  # binary: bit-exact
    # ASCII: 12 significant digits of the values, 6 of an uneven frequency axis (UFF's E13.5)
    asc = read_frf_uff(write_frf_uff(tmp_path / "box_ascii.uff", frf, binary=False))
    assert np.max(np.abs(asc.values - frf.values) / np.abs(frf.values)) < 1e-10
    assert np.max(np.abs(asc.frequency_hz / f - 1)) < 5e-6
    # the measured unit from the file gives the same coupled response as from the numbers
    unit_file = MeasuredUnit.from_frf("BOX", back.select(["z"]), ("d10",))
    unit_nums = MeasuredUnit("BOX", ("d10",), f, frf.values[:, 1:2, 1:2])
    grid = np.geomspace(25, 1900, 300)
    assert np.array_equal(solve(_system(unit_file), grid).psd, solve(_system(unit_nums), grid).psd)


def test_uff_accelerance_and_signed_directions(tmp_path):
    pytest.importorskip("pyuff")
    from impmob_uq.io.frf_files import read_frf_uff, write_frf_uff

    f = np.geomspace(20, 2000, 100)
    frf = _frf3(f)
    acc = FrfMatrix(f, np.linalg.inv(frf.values), frf.dofs, "accelerance", "synthetic")
    back = read_frf_uff(write_frf_uff(tmp_path / "acc.uff", acc))
    assert back.quantity == "accelerance"
    assert np.max(np.abs(back.apparent_mass().values - frf.values)) / np.max(np.abs(frf.values)) < 1e-12
    with pytest.raises(InputError, match=r"holds accelerance .* but quantity 'apparent_mass' was given"):
        read_frf_uff(tmp_path / "acc.uff", quantity="apparent_mass")


def _uff_sets(tmp_path, name, sets):
    import gc
    import warnings

    import pyuff

    path = tmp_path / name
    with warnings.catch_warnings():  # pyuff 2.5 leaves its binary-mode file handles to the collector
        warnings.simplefilter("ignore", ResourceWarning)
        pyuff.UFF(str(path)).write_sets(sets, mode="add")
        gc.collect()
    return path


def test_bad_uff_files_are_refused(tmp_path, monkeypatch):
    pyuff = pytest.importorskip("pyuff")
    from impmob_uq.io.frf_files import read_frf_uff

    f = np.geomspace(20, 2000, 20)

    def s58(**kw):
        base = dict(binary=1, func_type=4, rsp_node=1, rsp_dir=3, ref_node=1, ref_dir=3, ordinate_spec_data_type=13,
                    orddenom_spec_data_type=12, abscissa_spacing=0, data=np.ones(f.size, complex), x=f, id1="t")
        base.update(kw)
        return pyuff.prepare_58(**base)

    nodes = pyuff.prepare_15(node_nums=[1, 2], def_cs=[0, 0], disp_cs=[0, 0], color=[0, 0], x=[0.0, 1.0],
                             y=[0.0, 0.0], z=[0.0, 0.0])
    with pytest.raises(InputError, match=r"holds data set type\(s\) \[15\]; expected type 58"):
        read_frf_uff(_uff_sets(tmp_path, "nodes.uff", [nodes]))
    with pytest.raises(InputError, match=r"set 0 has function type 1; expected 4"):
        read_frf_uff(_uff_sets(tmp_path, "time.uff", [s58(func_type=1)]))
    with pytest.raises(InputError, match=r"set 1 has another frequency axis"):
        read_frf_uff(_uff_sets(tmp_path, "axes.uff", [s58(), s58(rsp_dir=1, x=f * 1.01)]))
    with pytest.raises(InputError, match=r"entry \(x, x\) is missing"):
        read_frf_uff(_uff_sets(tmp_path, "hole.uff", [s58(), s58(rsp_dir=1)]))
    with pytest.raises(InputError, match=r"states no ordinate data types; give quantity"):
        read_frf_uff(_uff_sets(tmp_path, "untyped.uff", [s58(ordinate_spec_data_type=0, orddenom_spec_data_type=0)]))
    with pytest.raises(InputError, match=r"UFF file .*: not found"):
        read_frf_uff(tmp_path / "absent.uff")
    # one symmetric pair given once is filled by reciprocity, with a note
    sym = read_frf_uff(_uff_sets(tmp_path, "sym.uff", [s58(), s58(rsp_dir=1, ref_dir=1), s58(rsp_dir=1)]))
    assert sym.dofs == ("x", "z") and any("reciprocity" in n for n in sym.notes)
    # pyuff missing: the install command is named
    monkeypatch.setitem(sys.modules, "pyuff", None)
    with pytest.raises(InputError, match=r'pip install -e "\.\[uff\]"'):
        read_frf_uff(tmp_path / "sym.uff")


def test_csv_matrix_round_trip_and_one_dof_layouts(tmp_path):
    from impmob_uq.io.frf_files import read_frf_csv, write_frf_csv

    f = np.geomspace(20, 2000, 50)
    frf = _frf3(f)
    back = read_frf_csv(write_frf_csv(tmp_path / "m.csv", frf, header="synthetic\nSI"))
    assert back.dofs == frf.dofs and np.array_equal(back.values, frf.values) and np.array_equal(back.frequency_hz, f)
    z = frf.values[:, 1, 1]
    (tmp_path / "reim.csv").write_text("frequency_hz,re,im\n" + "".join(
        f"{float(a)!r},{float(b.real)!r},{float(b.imag)!r}\n" for a, b in zip(f, z)))
    (tmp_path / "polar.csv").write_text("# magnitude [kg], phase [deg]\nfrequency_hz, magnitude, phase_deg\n" + "".join(
        f"{float(a)!r},{float(abs(b))!r},{float(np.rad2deg(np.angle(b)))!r}\n" for a, b in zip(f, z)))
    for name in ("reim.csv", "polar.csv"):
        got = read_frf_csv(tmp_path / name, dof="z")
        assert got.dofs == ("z",) and np.max(np.abs(got.values[:, 0, 0] - z) / np.abs(z)) < 1e-13
    # a 0 Hz first row is dropped with a note
    (tmp_path / "zero.csv").write_text("frequency_hz,re,im\n0,1,0\n10,1,0\n20,1,0\n")
    got = read_frf_csv(tmp_path / "zero.csv")
    assert got.frequency_hz.tolist() == [10.0, 20.0] and "0 Hz point dropped" in got.notes[0]


@pytest.mark.parametrize("text, match", [
    ("frequency_hz,re,im\n10,1,0\n,1,0\n30,1,0\n", r"frequency_hz is missing in row 2"),
    ("frequency_hz,re,im\n10,1,0\n30,1,0\n20,1,0\n", r"does not follow .*strictly increasing"),
    ("frequency_hz,re,im\n10,1,0\n20,,0\n", r"a value is missing in row 2"),
    ("frequency_hz,re,im\n10,1,0\n20,abc,0\n", r"column 're' row 2 is 'abc'"),
    ("f,re,im\n10,1,0\n20,1,0\n", r"no frequency_hz column"),
    ("frequency_hz,re:z:z\n10,1\n20,1\n", r"entry \(z, z\) has no im:z:z column"),
    ("frequency_hz,re:z:z,im:z:z,re:x:x,im:x:x\n10,1,0,1,0\n20,1,0,1,0\n", r"entry \(z, x\) is missing"),
    ("frequency_hz,mass\n10,1\n20,1\n", r"column 'mass' is not an entry"),
])
def test_bad_csv_files_give_one_clear_error(tmp_path, text, match):
    from impmob_uq.io.frf_files import read_frf_csv

    (tmp_path / "bad.csv").write_text(text)
    with pytest.raises(InputError, match=match):
        read_frf_csv(tmp_path / "bad.csv")


def test_a_file_dof_list_must_match_the_unit():
    frf = _frf3(np.geomspace(20, 2000, 10))
    with pytest.raises(InputError, match=r"DOF\(s\) \['y'\] not in the file; its DOFs are \['x', 'z', 'ry'\]"):
        MeasuredUnit.from_frf("U", frf, ("U.y",), file_dofs=("y",))
    with pytest.raises(InputError, match=r"gives DOFs \['x', 'z', 'ry'\] and the unit has \['U.z'\]"):
        MeasuredUnit.from_frf("U", frf, ("U.z",))


# --------------------------------------------------------------------------- study-file kind "measured"
EQUIPMENT = __import__("pathlib").Path(__file__).resolve().parent / "data" / "equipment"


def _read(data, plate=False, name="HERITAGE"):
    from impmob_uq.study.config_measured import MEASURED_UNIT_KEYS, read_measured_unit
    from impmob_uq.study.config_reader import Problems, Table

    problems = Problems()
    keys = ("name", "kind", "position_m", "total_mass_kg", "q", "damping", "description", "source") + \
        MEASURED_UNIT_KEYS
    t = Table(problems, "units[0]", dict(data), keys, EQUIPMENT)
    return read_measured_unit(t, name, plate), problems.items


def test_study_file_measured_unit_reads_the_shipped_synthetic_data():
    b, problems = _read({"kind": "measured", "file": "box_measured_z.csv", "total_mass_kg": 8.5})
    assert not problems
    assert b.dofs == ["HERITAGE.z"] and b.n_modes == 0 and b.fit is None and b.band_hz == (10.0, 2500.0)
    unit = b.build(None)
    assert isinstance(unit, MeasuredUnit) and unit.total_mass_kg == 8.5
    # the 3 x 3 UFF, two of its DOFs
    b, problems = _read({"kind": "measured", "file": "box_measured_xyz.uff", "dofs": ["x", "z"], "point": "P"})
    assert not problems and b.dofs == ["P.x", "P.z"] and b.points == []
    assert b.build(None).apparent_mass.shape == (600, 2, 2)
    # on a plate point: its z DOF only
    b, problems = _read({"kind": "measured", "file": "box_measured_xyz.uff", "dofs": ["z"], "point": "P",
                         "position_m": [0.2, 0.3]}, plate=True)
    assert not problems and b.dofs == ["P.z"] and b.points == [("P.z", [0.2, 0.3])]
    _, problems = _read({"kind": "measured", "file": "box_measured_xyz.uff", "position_m": [0.2, 0.3]}, plate=True)
    assert any(p.startswith("units[0].dofs:") and "expected dofs = ['z']" in p for p in problems), problems


def test_study_file_measured_unit_with_a_fit_is_a_modal_unit():
    """The shipped CSV (1 % noise) fitted: the three modes of make_equipment_data.py (120, 310, 780 Hz)."""
    b, problems = _read({"kind": "measured", "file": "box_measured_z.csv", "fit": True, "total_mass_kg": 8.5})
    assert not problems
    unit = b.build(None)
    assert isinstance(unit, EquipmentUnit) and b.n_modes == 3 == unit.n_modes
    assert unit.natural_frequency_hz == pytest.approx([120.0, 310.0, 780.0], rel=1e-3)
    assert unit.participation[:, 0] ** 2 == pytest.approx([4.0, 2.0, 1.0], rel=0.02)
    assert b.fit.rms_relative_error["all"] < 0.012 and any("modal fit: 3 modes" in n for n in b.notes)


@pytest.mark.parametrize("data, key, fragment", [
    ({"kind": "measured"}, "file", "missing"),
    ({"kind": "measured", "file": "absent.csv"}, "file", "not found"),
    ({"kind": "measured", "file": "box_measured_z.csv", "dofs": ["x"]}, "file", "DOF(s) ['x'] not in the file"),
    ({"kind": "measured", "file": "box_measured_xyz.uff", "quantity": "accelerance"}, "file",
     "holds apparent_mass"),
    ({"kind": "measured", "file": "box_measured_z.csv", "fit_modes": 3}, "fit_modes", "without fit = true"),
    ({"kind": "measured", "file": "box_measured_z.csv", "q": 20}, "q", "not used by a measured unit"),
    ({"kind": "measured", "file": "box_measured_z.csv", "format": "xls"}, "format", "not allowed"),
    ({"kind": "measured", "file": "box_measured_z.csv", "fit": True, "fit_band_hz": [3000, 4000]}, "fit",
     "holds 0 measured points"),
])
def test_study_file_measured_unit_problems(data, key, fragment):
    from impmob_uq.study.config_measured import MEASURED_UNIT_KEYS, read_measured_unit
    from impmob_uq.study.config_reader import Problems, Table

    problems = Problems()
    keys = ("name", "kind", "position_m", "total_mass_kg", "q", "damping") + MEASURED_UNIT_KEYS
    assert read_measured_unit(Table(problems, "units[0]", data, keys, EQUIPMENT), "HERITAGE", False) is None
    assert any(p.startswith(f"units[0].{key}:") and fragment in p for p in problems.items), problems.items


# --------------------------------------------------------------------------- a unit on two feet, batches
def _two_foot():
    """The exact apparent mass of a rigid-based modal unit on two beam nodes (w DOFs d6, d14; T maps
    the reference heave and pitch to the feet), as a measured unit with the same attachment."""
    x = np.array([0.4, 0.8])
    T = np.column_stack([np.ones(2), -(x - 0.6)])
    modal = EquipmentUnit("U", ("d6", "d14"), [45.0, 140.0, 410.0], 0.03,
                          [[0.5, 0.08], [0.3, -0.05], [0.2, 0.03]], [[0.3, 0.02], [0.02, 0.01]],
                          attachment=T, reference_dofs=("U.z", "U.ry"))
    f = np.geomspace(5, 3000, 900)
    meas = MeasuredUnit("U", ("d6", "d14"), f, modal.apparent_mass_matrix(2 * np.pi * f), attachment=T,
                        reference_dofs=("U.z", "U.ry"))
    return modal, meas, f


def test_a_measured_unit_on_two_feet_gives_the_modal_units_response():
    """The unit protocol's attachment: interface and reference channels of the measured unit equal the
    modal unit's (no noise, the study grid on the measured points: rounding, 1e-10)."""
    modal, meas, f = _two_foot()
    car, _ = beam_carrier([6, 14])
    exc = Excitation.base(FlatSpectrum(1.0))
    a = solve(CoupledSystem(car, (modal,), exc), f, keep_transfer=True, include_modal=False)
    b = solve(CoupledSystem(car, (meas,), exc), f, keep_transfer=True, include_modal=False)
    assert a.channels.names == b.channels.names and any("/ref_accel/" in n for n in b.channels.names)
    assert np.max(np.abs(b.psd - a.psd) / np.abs(a.psd).max(axis=0)) < 1e-10
    assert np.max(np.abs(b.h_reference["U"] - a.h_reference["U"])) / np.max(np.abs(a.h_reference["U"])) < 1e-10


def test_a_batched_carrier_with_a_measured_unit_equals_the_loop():
    """The measured unit has no batch axes: with 3 carrier samples in one call each sample equals its own
    solve (1e-12)."""
    from dataclasses import replace

    car, _ = beam_carrier([4, 10, 16], with_g=False)  # full modal base (a scaled G would not fit the modes)
    f = np.geomspace(20, 2000, 300)
    meas = MeasuredUnit("BOX", ("d10",), f, exact(f))
    fn = car.natural_frequency_hz * np.array([[0.95], [1.0], [1.08]])
    exc = Excitation.base(FlatSpectrum(1.0))
    batch = solve(CoupledSystem(replace(car, natural_frequency_hz=fn), (meas,), exc), f)
    for s in range(3):
        one = solve(CoupledSystem(replace(car, natural_frequency_hz=fn[s]), (meas,), exc), f)
        assert np.max(np.abs(batch.psd[s] - one.psd) / np.abs(one.psd).max(axis=0)) < 1e-12


def test_the_fit_of_a_unit_on_two_feet_keeps_its_attachment():
    from impmob_uq.equipment.modal_fit import fit_measured_unit

    _modal, meas, _f = _two_foot()
    fit = fit_measured_unit(meas, n_modes=3)
    u = fit.unit
    assert u.interface_dofs == ("d6", "d14") and u.reference_dofs == ("U.z", "U.ry")
    assert np.array_equal(u.attachment, meas.attachment)
    assert u.natural_frequency_hz == pytest.approx([45.0, 140.0, 410.0], rel=1e-6)  # exact data: rounding
    assert fit.rms_relative_error["all"] < 1e-6


def test_a_study_file_with_a_measured_unit_loads_and_solves(tmp_path):
    """tests/data/study_table.toml with unit B replaced by the shipped synthetic measurement (the unit of
    make_equipment_data.py: 8.5 kg, modes 120/310/780 Hz, 1 % noise): as measured it is not sampled; with
    fit = true its three fitted modes are UQ parameters. On a fine grid (3000 points) the interface rms of
    the measured unit is within 1 % of the exact modal unit's (observed 0.48 %: the noise averages out),
    the fitted unit's too (observed 3e-6: the fit averages the noise). (On the fixture's own 100-point
    grid the measured unit is 12 % off: the noise at the few points near the coupled resonance is
    amplified by |S| ~ Q, see the noise-bound test above, and does not average out; the exact FRF as
    measured data gives 5e-7 there.)"""
    import shutil
    from dataclasses import replace

    from impmob_uq.study.config import load_study

    data = __import__("pathlib").Path(__file__).resolve().parent / "data"
    for f in ("study_table_modes.csv", "study_table_compliance.csv", "study_unit_modes.csv", "study_input_psd.csv"):
        shutil.copy(data / f, tmp_path / f)
    shutil.copy(EQUIPMENT / "box_measured_z.csv", tmp_path / "box.csv")
    text = (data / "study_table.toml").read_text()
    old = '[[units]]\nname = "B"\nmodes = [[480.0, 1.5]]\nq = [25]\ntotal_mass_kg = "2000 g"'
    assert old in text
    new = '[[units]]\nname = "B"\nkind = "measured"\nfile = "box.csv"\ntotal_mass_kg = 8.5'
    (tmp_path / "measured.toml").write_text(text.replace(old, new))
    (tmp_path / "fitted.toml").write_text(text.replace(old, new + "\nfit = true"))
    meas, fitted = load_study(tmp_path / "measured.toml"), load_study(tmp_path / "fitted.toml")
    assert isinstance(meas.system.units[1], MeasuredUnit) and not any(n.startswith("B.") for n in meas.space.names)
    assert {"B.f1", "B.f2", "B.f3"} <= set(fitted.space.names)
    exact_b = EquipmentUnit("B", ("B.z",), FN, XI, np.sqrt(MEFF)[:, None], [[MB]])
    fine = np.geomspace(20, 2000, 3000)
    ref = solve(replace(meas.system, units=(meas.system.units[0], exact_b)), fine)
    ch = ref.channels.index("B", "accel", "B.z")
    g_ref = ref.grms()[ch]
    assert abs(solve(fitted.system, fine).grms()[ch] / g_ref - 1) < 0.01
    assert abs(solve(meas.system, fine).grms()[ch] / g_ref - 1) < 0.01


def test_the_acoustic_path_takes_a_measured_unit():
    """An acoustic field on a plate carrier: the measured unit from the exact FRF gives the modal unit's
    PSDs (study grid on the measured points: 1e-10)."""
    from impmob_uq.carriers.plate import SimplySupportedPlate
    from impmob_uq.model import Source
    from impmob_uq.physics.acoustic import AcousticField, SplTable

    plate = SimplySupportedPlate.from_first_frequency(1.2, 0.9, 26.8, 116.6)
    car = plate.carrier([(0.4, 0.3)], ["BOX.z"], max_frequency_hz=3000.0, damping=0.03, n_terms=100,
                        surface_grid=(12, 9))
    third = [20, 25, 31.5, 40, 50, 63, 80, 100, 125, 160, 200, 250, 315, 400, 500, 630, 800, 1000, 1250, 1600, 2000]
    # c = 1e12 m/s: the k -> 0 limit (a uniform pressure), whose joint acceptances are quick to tabulate
    src = Source("acoustic", "surface", SplTable(third, [130.0] * 21, "third_octave"),
                 field=AcousticField(sound_speed_m_s=1e12))
    f = np.geomspace(20.0, 2000.0, 300)
    modal = modal_unit("BOX.z")
    meas = MeasuredUnit("BOX", ("BOX.z",), f, exact(f, modal))
    a = solve(CoupledSystem(car, (modal,), Excitation((src,))), f, include_modal=False)
    b = solve(CoupledSystem(car, (meas,), Excitation((src,))), f, include_modal=False)
    assert a.channels.names == b.channels.names
    assert np.max(np.abs(b.psd - a.psd) / np.abs(a.psd).max(axis=0)) < 1e-10
