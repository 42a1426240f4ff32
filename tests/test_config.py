"""Study files: shipped studies load; broken files report every problem with its key path."""

from __future__ import annotations

import hashlib
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.errors import InputError
from impmob_uq.study.config import StudyError, load_study, validate_study

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
DATA = Path(__file__).resolve().parent / "data"
QUICK = STUDIES / "quick.toml"



def _study_docs() -> str:
    """docs/study_file.md and the pages it links for the other unit and carrier kinds
    (docs/study_file_*.md)."""
    docs = ROOT / "docs"
    return "\n".join(p.read_text() for p in [docs / "study_file.md", *sorted(docs.glob("study_file_*.md"))])

def _problems(path) -> list[str]:
    with pytest.raises(StudyError) as info:
        load_study(path)
    err = info.value
    assert err.problems == validate_study(path)
    for p in err.problems:  # str() lists them all
        assert p in str(err)
    return err.problems


def _mutated(tmp_path, replacements, source=QUICK, append="") -> Path:
    text = source.read_text()
    for old, new in replacements:
        assert old in text, f"fixture text {old!r} not in {source.name}"
        text = text.replace(old, new, 1)
    path = tmp_path / "study.toml"
    path.write_text(text + append)
    return path


def _has(problems, key, *fragments):
    """One problem starts with ``key:`` and contains every fragment."""
    hits = [p for p in problems if p.startswith(f"{key}:") and all(f in p for f in fragments)]
    assert hits, f"no problem at {key!r} with {fragments}; got:\n" + "\n".join(problems)


# ------------------------------------------------------------------------- shipped studies
def test_quick_study_loads():
    s = load_study(QUICK)
    assert s.name == "quick"
    assert s.f_hz.shape == (200,) and s.f_hz[0] == pytest.approx(20.0) and s.f_hz[-1] == pytest.approx(2000.0)
    assert not s.f_hz.flags.writeable
    assert [u.name for u in s.system.units] == ["BOX-A", "BOX-B", "BOX-C"]
    assert s.system.carrier.dof_labels[:3] == ("BOX-A.z", "BOX-B.z", "BOX-C.z")
    assert s.system.carrier.natural_frequency_hz[0] == pytest.approx(150.0)
    assert 6 <= s.space.dimension <= 8
    assert set(s.space.names) >= {"BOX-A.f1", "BOX-C.Q1", "carrier.stiffness", "input.level"}
    assert s.parameter_targets["BOX-B.f1"].unit == "BOX-B" and s.parameter_targets["BOX-B.f1"].modes == (0,)
    assert s.sha256 == hashlib.sha256(QUICK.read_bytes()).hexdigest() and s.text == QUICK.read_text()
    # Saltelli N (k + 2) rows, times the R = 8 randomized-QMC replicates of the honest intervals
    assert s.expected_runs() == {"monte_carlo": 64, "sobol": 8 * 32 * (8 + 2), "morris": 9 * 8}
    assert len(s.bindings()) == s.space.dimension
    d = s.designs["monte_carlo"].make(s.space)
    assert d.values.shape == (64, s.space.dimension) and d.seed == 12345
    assert s.designs["sobol"].seed == 12346 and s.designs["morris"].seed == 12347
    assert s.outputs.percentile_fractions == (0.5, 0.84, 0.95, 0.977, 0.99)
    assert (s.levels.beta, s.levels.gamma, s.levels.margin_db) == (0.95, 0.5, 3.0)
    # the input spec written as start + slopes reaches the GEVS plateau
    assert s.system.excitation.sources[0].psd.asd_at(100.0) == pytest.approx(0.16)


def test_quick_study_nominal_solve():
    from impmob_uq.solver import solve

    s = load_study(QUICK)
    r = solve(s.system, s.f_hz)
    assert np.all(np.isfinite(r.grms())) and np.all(r.grms() > 0)


def test_main_plate_study_loads():
    s = load_study(STUDIES / "metop_panel_uq_plate.toml")
    names = [u.name for u in s.system.units]
    assert names == ["MEPED", "EPC-A", "EPC-B", "DBU", "SSPA-A", "SSPA-B", "MPU", "HRS"]
    meped = s.system.units[0]
    np.testing.assert_allclose(meped.natural_frequency_hz, [253, 312, 453, 691, 820, 940])
    np.testing.assert_allclose(np.sum(meped.participation**2), 8.216)
    assert s.system.carrier.natural_frequency_hz[0] == pytest.approx(116.6)
    assert s.system.carrier.natural_frequency_hz[-1] <= 6000.0
    # 13 unit modes x (f, Q, m) + stiffness + common damping + 5 damping scatters + input level
    assert s.space.dimension == 47
    fit = s.heritage["MEPED.f1"]
    assert fit.spread == "upper" and fit.n == 14 and 0.10 <= fit.distribution.cov <= 0.15
    assert s.designs["monte_carlo"].method == "lhs" and s.designs["monte_carlo"].n == 1000
    assert s.designs["sobol"].n == 256
    assert sum(s.expected_runs().values()) == 1000 + 8 * 256 * 49  # R = 8 Sobol replicates


def test_main_study_differs_from_plate_twin_only_in_carrier():
    def body(path):
        text = path.read_text()
        text = text[text.index("[study]"):]
        start, end = text.index("[carrier]\n"), text.index("# ----" + "-" * 20)
        return (text[:start] + text[end:]).replace('name = "metop_panel_uq_plate"', 'name = "metop_panel_uq"')

    assert body(STUDIES / "metop_panel_uq.toml") == body(STUDIES / "metop_panel_uq_plate.toml")


def test_main_study_uses_carrier_file():
    # the main study reads the CalculiX-derived carrier committed in studies/data (79 modes to 6 kHz,
    # static compliance at the eight interface points)
    path = STUDIES / "metop_panel_uq.toml"
    s = load_study(path)
    assert s.carrier.kind == "file" and s.space.dimension == 47
    assert s.system.carrier.n_modes == 79 and s.system.carrier.static_compliance.shape == (8, 8)


def test_table_carrier_fixture():
    s = load_study(DATA / "study_table.toml")
    assert s.carrier.kind == "table" and s.carrier.max_frequency_hz == 2500.0
    assert s.system.carrier.static_compliance is not None
    assert s.frequency.max_hz == 2000.0  # "2 kHz"
    assert s.system.units[1].total_mass_kg == pytest.approx(2.0)  # "2000 g"
    np.testing.assert_allclose(s.system.units[0].damping_ratio, [1 / 40, 1 / 30])
    assert s.space.groups == (("carrier", ("carrier.damping", "carrier.stiffness")),
                              ("A", ("A.f1", "A.f2")), ("B", ("B.f1",)))
    assert s.expected_runs() == {"sobol": 8 * 16 * (3 + 2)}  # R = 8 replicates
    assert any("below 1.5 x" in n for n in s.notes)


# ------------------------------------------------------------------------ every kind, one reader
FE_STUDY = STUDIES / "metop_panel_fe" / "metop_panel_fe.toml"
TWO_DOF = STUDIES / "two_dof.toml"


def test_every_kind_loads_into_a_frozen_study_object():
    import dataclasses

    from impmob_uq.study.config import FEValidationStudy, Study, TwoDofStudy

    two = load_study(TWO_DOF)
    assert isinstance(two, TwoDofStudy) and (two.name, two.kind) == ("two_dof", "two_dof")
    assert two.settings.mass_ratios == (0.0, 0.1, 0.25, 0.5, 1.0)
    assert two.settings.frf_case.frequency_ratio == 2.0 and two.settings.frequency_ratio.count == 241
    assert two.sha256 == hashlib.sha256(TWO_DOF.read_bytes()).hexdigest()
    fe = load_study(FE_STUDY)
    assert isinstance(fe, FEValidationStudy) and (fe.name, fe.kind) == ("metop_panel_fe", "metop_panel_fe")
    assert [u.name for u in fe.units] == ["MEPED", "EPC-A", "EPC-B", "DBU", "SSPA-A", "SSPA-B", "MPU", "HRS"]
    assert fe.points["HRS.z"] == (1.05, 0.75) and fe.analysis.truncations_hz == (1000.0, 2000.0, 6000.0)
    assert fe.panel.n_elements_x == 24 and fe.first_frequency_hz == 116.6 and fe.sweep.unit == "MEPED"
    assert isinstance(load_study(QUICK), Study)
    for s in (two, fe):
        with pytest.raises(dataclasses.FrozenInstanceError):
            s.text = ""
        assert load_study(s.path).kind == s.kind and validate_study(s.path) == []
        assert s.name in s.describe()


def test_broken_fe_study_is_refused_with_every_problem(tmp_path):
    # defect 4: 'impmob-uq validate' passed length_x_m = "oops" (rc 0); the FE file is now read by
    # the same Table reader as the UQ studies
    path = _mutated(tmp_path, [("length_x_m = 1.2", 'length_x_m = "oops"'), ("n_masses = 21", "n_masses = 2.5"),
                               ("bias = 3.0", "bias = 3.0\nbiass = 1"), ('unit = "MEPED"', 'unit = "MEPD"')],
                    source=FE_STUDY)
    problems = _problems(path)
    _has(problems, "panel.length_x_m", "'oops' is not a number")
    _has(problems, "sweep.n_masses", "expected an integer")
    _has(problems, "analysis.biass", "unknown key", "did you mean 'bias'?")
    _has(problems, "sweep.unit", "'MEPD' is not a unit", "did you mean 'MEPED'?")
    assert len(problems) == 4


def test_fe_unit_off_the_mesh_and_bad_modes(tmp_path):
    path = _mutated(tmp_path, [("x_m = 0.30", "x_m = 0.31"), ("modes = [[464.0, 5.19]]", "modes = [[464.0, -5.19]]"),
                               ("modes = [[1249.0, 0.388]]", "modes = [1249.0, 0.388]")], source=FE_STUDY)
    problems = _problems(path)
    _has(problems, "units.list[0]", "not on a mesh node")
    _has(problems, "units.list[1].modes[0][1]", "out of range")
    _has(problems, "units.list[3].modes[0]", "expected a row [frequency_hz, effective_mass_kg]")


def test_broken_two_dof_study_is_refused_with_every_problem(tmp_path):
    path = _mutated(tmp_path, [("damping1 = 0.05", "damping1 = 0.0"), ("count = 241", "count = 2.5"),
                               ("omega_max = 10.0", "omega_max = 0.05"), ("[two_dof]\n", "[two_dof]\nxi1 = 0.1\n")],
                    source=TWO_DOF)
    problems = _problems(path)
    _has(problems, "two_dof.damping1", "out of range", "> 0")
    _has(problems, "two_dof.frequency_ratio.count", "expected an integer")
    _has(problems, "two_dof.frf_case.omega_max", "out of range", "> 0.1")
    _has(problems, "two_dof.xi1", "unknown key")
    assert len(problems) == 4
    bad_top = tmp_path / "top.toml"
    bad_top.write_text('[study]\nkind = "two_dof"\n[frequency]\nmin_hz = 1\n')
    assert _problems(bad_top) == ["frequency: unknown key; expected one of ['study', 'two_dof']"]
    unknown = tmp_path / "kind.toml"
    unknown.write_text('[study]\nkind = "modal"\n')
    (p,) = _problems(unknown)
    assert p.startswith("study.kind: 'modal' is unknown")


def test_study_from_dict_or_toml_text_equals_the_file(tmp_path):
    import tomllib

    from impmob_uq.study.config import dump_toml

    config = tomllib.loads(QUICK.read_text())
    from_file = load_study(QUICK)
    from_dict = load_study(config, base_dir=STUDIES)
    from_text = load_study(QUICK.read_text().replace("[study]\n", "[study]\n", 1), base_dir=STUDIES)
    assert from_dict.path is None and from_dict.file_name == "<python>"
    assert tomllib.loads(from_dict.text) == config and tomllib.loads(dump_toml(config)) == config
    for s in (from_dict, from_text):
        assert s.name == "quick" and s.space.names == from_file.space.names
        np.testing.assert_array_equal(s.f_hz, from_file.f_hz)
        np.testing.assert_array_equal(s.system.carrier.mode_shapes, from_file.system.carrier.mode_shapes)
    assert from_text.sha256 == from_file.sha256  # the same text, the same hash
    # numpy values in a dict are written as plain TOML numbers
    two = load_study({"study": {"name": "sec2", "kind": "two_dof"},
                      "two_dof": {"mass_ratios": np.array([0.0, 0.5]), "damping1": np.float64(0.02)}})
    assert two.settings.mass_ratios == (0.0, 0.5) and two.settings.damping1 == 0.02
    assert two.settings.damping2 == 0.05  # the default


def test_dict_and_text_sources_need_a_name_and_relative_paths_use_base_dir(tmp_path, monkeypatch):
    import tomllib

    config = tomllib.loads((DATA / "study_table.toml").read_text())
    config["study"].pop("name", None)
    problems = validate_study(config, base_dir=DATA)
    assert problems == ["study.name: missing; expected a name (a study given as a dict or TOML text has no "
                        "file name to take it from)"]
    config["study"]["name"] = "table"
    assert load_study(config, base_dir=DATA).carrier.source == DATA / "study_table_modes.csv"
    monkeypatch.chdir(tmp_path)  # default base_dir: the current folder, where the data files are not
    assert any(p.startswith("carrier.") and "not found" in p for p in validate_study(config))
    config["study"]["name"] = "../escape"
    assert any(p.startswith("study.name: '../escape' cannot name a results folder")
               for p in validate_study(config, base_dir=DATA))


def test_string_that_is_neither_a_file_nor_toml():
    with pytest.raises(StudyError) as info:
        load_study("studies/no_such_study.toml")
    assert info.value.problems == ["'studies/no_such_study.toml' is neither an existing study file nor valid TOML "
                                   "text; expected a path to a .toml file, TOML text or a dict"]
    (p,) = validate_study("[study]\nname = \n")
    assert p.startswith("not valid TOML:")
    (p,) = validate_study(42)
    assert p.startswith("study given as the integer 42; expected a path")


def test_relative_paths_resolve_against_the_study_folder(tmp_path, monkeypatch):
    folder = tmp_path / "deep" / "study"
    folder.mkdir(parents=True)
    for name in ("study_table.toml", "study_table_modes.csv", "study_table_compliance.csv",
                 "study_unit_modes.csv", "study_input_psd.csv"):
        shutil.copy(DATA / name, folder / name)
    monkeypatch.chdir(tmp_path)
    assert load_study("deep/study/study_table.toml").carrier.source == folder / "study_table_modes.csv"


def test_study_error_is_an_input_error(tmp_path):
    path = _mutated(tmp_path, [("points = 200", "points = 0")])
    with pytest.raises(ValueError) as info:
        load_study(path)
    assert isinstance(info.value, InputError) and isinstance(info.value, StudyError)
    assert str(info.value).startswith(f"study file {str(path)!r}: 1 problem\n  - frequency.points:")


# ------------------------------------------------------------------------ broken files
CASES = {
    "unknown top-level key": (
        [("[sampling]\n", "[samplng]\nseed = 1\n\n[sampling]\n")],
        "samplng", ["unknown key", "did you mean 'sampling'?"]),
    "unknown carrier key": (
        [("damping = 0.02 ", "dampin = 0.02 ")], "carrier.dampin", ["did you mean 'damping'?"]),
    "unknown unit key": (
        [("modes = [[480.0, 1.5]]\nq = 20", "modes = [[480.0, 1.5]]\nqq = 20")], "units[1].qq",
        ["unknown key", "did you mean 'q'?"]),
    "unknown nested key": (
        [("n_base = 32", "n_bse = 32")], "sampling.sobol.n_bse", ["did you mean 'n_base'?"]),
    "unknown key in inline table": (
        [('{ dist = "uniform", low = -1.0, high = 1.0 }', '{ dist = "uniform", low = -1.0, hihg = 1.0 }')],
        "parameters[1].distribution", ["unknown field(s) ['hihg']"]),
    "string for an integer": (
        [("points = 200", 'points = "200"')], "frequency.points", ["expected an integer, got the string '200'"]),
    "float for an integer": (
        [("points = 200", "points = 200.5")], "frequency.points", ["expected an integer, got the number 200.5"]),
    "bool for a number": (
        [("mass_kg = 8.0", "mass_kg = true")], "carrier.mass_kg", ["expected a number [kg], got the boolean true"]),
    "negative mass": (
        [("mass_kg = 8.0", "mass_kg = -8.0")], "carrier.mass_kg", ["-8 kg is out of range", "> 0 kg"]),
    "zero frequency": (
        [("min_hz = 20.0", "min_hz = 0.0")], "frequency.min_hz", ["0 Hz is out of range"]),
    "min above max": (
        [("min_hz = 20.0", "min_hz = 3000.0")], "frequency.max_hz", ["expected min_hz < max_hz"]),
    "unit of the wrong kind": (
        [("max_frequency_hz = 6000.0", 'max_frequency_hz = "6 kg"')], "carrier.max_frequency_hz",
        ["unit 'kg' in '6 kg' does not parse as Hz", "'kHz'"]),
    "number that does not parse": (
        [("max_frequency_hz = 6000.0", 'max_frequency_hz = "six kHz"')], "carrier.max_frequency_hz",
        ["is not a number with a unit"]),
    "missing required key": (
        [("length_x_m = 0.8\n", "")], "carrier.length_x_m", ["missing; expected a number [m]"]),
    "missing unit modes file": (
        [("modes = [[900.0, 0.6]]", 'modes_file = "nope/box_c.csv"')], "units[2].modes_file",
        ["unit modal table 'nope/box_c.csv' not found"]),
    "unit modes and modes_file": (
        [("modes = [[900.0, 0.6]]", 'modes = [[900.0, 0.6]]\nmodes_file = "x.csv"')], "units[2]",
        ["give only one of ['modes', 'modes_file']"]),
    "bad unit mode row": (
        [("modes = [[480.0, 1.5]]", "modes = [[480.0, -1.5, 3]]")], "units[1].modes[0]",
        ["expected a pair [frequency_hz, effective_mass_kg]"]),
    "negative effective mass": (
        [("modes = [[480.0, 1.5]]", "modes = [[480.0, -1.5]]")], "units[1].modes[0]",
        ["effective mass -1.5 kg; expected a mass > 0 kg"]),
    "unit without damping": (
        [("modes = [[480.0, 1.5]]\nq = 20", "modes = [[480.0, 1.5]]")], "units[1]",
        ["missing; give one of ['q', 'damping']"]),
    "wrong number of per-mode Q": (
        [("effective mass kg]\nq = 20", "effective mass kg]\nq = [20]")],
        "units[0].q", ["1 value(s); expected 2"]),
    "total mass below effective masses": (
        [("total_mass_kg = 2.0", "total_mass_kg = 1.0")], "units[1].total_mass_kg",
        ["less than the sum of the effective masses 1.5 kg"]),
    "duplicate unit names": (
        [('name = "BOX-C"', 'name = "BOX-B"')], "units[2].name", ["'BOX-B' is used by another unit"]),
    "unit name with a dot": (
        [('name = "BOX-C"', 'name = "BOX.C"')], "units[2].name", ["letters, digits, '_' or '-' only"]),
    "position outside the plate": (
        [("position_m = [0.55, 0.35]", "position_m = [0.95, 0.35]")], "units[1].position_m",
        ["[0.95, 0.35] m lies outside the plate [0, 0.8] x [0, 0.6] m"]),
    "position with three values": (
        [("position_m = [0.55, 0.35]", "position_m = [0.55, 0.35, 0.0]")], "units[1].position_m",
        ["3 value(s); expected 2"]),
    "spec breakpoints decreasing": (
        [("start = [20.0, 0.026]\nsegments = [", 'spec = [[20.0, 0.01], [10.0, 0.02], [2000.0, 0.01]]\nxsegments = [')],
        "excitation.spec", ["strictly increasing"]),
    "spec not covering the grid": (
        [("min_hz = 20.0", "min_hz = 10.0")], "excitation.start",
        ["covers 20-2000 Hz but the analysis grid runs 10-2000 Hz"]),
    "spec breakpoint not a pair": (
        [("start = [20.0, 0.026]\nsegments = [", "spec = [[20.0], [2000.0, 0.01]]\nxsegments = [")],
        "excitation.spec", ["expected at least 2 breakpoints"]),
    "negative spec level": (
        [("{ level = 0.16, to_hz = 800.0 }", "{ level = -0.16, to_hz = 800.0 }")],
        "excitation.segments[1].level", ["out of range"]),
    "segment with slope and level": (
        [("{ level = 0.16, to_hz = 800.0 }", "{ level = 0.16, slope_db_oct = 0.0, to_hz = 800.0 }")],
        "excitation.segments[1]", ["give only one of ['slope_db_oct', 'level']"]),
    "unknown base direction": (
        [('direction = "z"', 'direction = "x"')], "excitation.direction",
        ["'x' is not a base direction of the carrier", "expected one of ['z']"]),
    "unknown distribution name": (
        [('dist = "loguniform"', 'dist = "logunifrom"')], "parameter_sets[1].distribution",
        ["'logunifrom' is unknown", "loguniform"]),
    "distribution out of range": (
        [('cov = 0.05 }', 'cov = -0.05 }')], "parameters[0].distribution", ["cov", "positive"]),
    "unknown unit in target": (
        [], "parameters[2].target", ["unit 'BOX-D' is not in the study"],
        '\n[[parameters]]\nname = "x"\ntarget = "unit:BOX-D.frequency[1]"\n'
        'distribution = { dist = "uniform", low = 0.9, high = 1.1 }\n'),
    "mode index out of range": (
        [], "parameters[2].target", ["mode index 3 out of range; expected 1..1"],
        '\n[[parameters]]\nname = "x"\ntarget = "unit:BOX-B.frequency[3]"\n'
        'distribution = { dist = "uniform", low = 0.9, high = 1.1 }\n'),
    "unknown target field": (
        [], "parameters[2].target", ["field 'stiffnes' unknown for carrier"],
        '\n[[parameters]]\nname = "x"\ntarget = "carrier.stiffnes"\n'
        'distribution = { dist = "uniform", low = 0.9, high = 1.1 }\n'),
    "offset_db on a frequency": (
        [('target = "carrier.stiffness"\n', 'target = "carrier.stiffness"\nmode = "offset_db"\n')],
        "parameters[0].mode", ["'offset_db' applies to excitation.level only"]),
    "unknown unit in a set": (
        [('target = "unit:*.frequency[1]"', 'target = "unit:*.frequency[1]"\nunits = ["BOX-A", "BOX-Z"]')],
        "parameter_sets[0].units", ["['BOX-Z'] not in the study"]),
    "bad name template": (
        [('name = "{unit}.f1"', 'name = "{unt}.f1"')], "parameter_sets[0].name", ["unknown placeholder"]),
    "name template without the unit": (
        [('name = "{unit}.f1"', 'name = "f1"')], "parameters", ["duplicate parameter names ['f1']"]),
    "heritage column missing": (
        [('distribution = { dist = "lognormal", median = 1.0, cov = 0.12 }',
          f'heritage = {{ file = "{(STUDIES / "heritage" / "unit_frequency_ratios.csv").as_posix()}", '
          'column = "ratio" }')],
        "parameter_sets[0].heritage", ["column 'ratio' not found", "'f_ratio'"]),
    "heritage file missing": (
        [('distribution = { dist = "lognormal", median = 1.0, cov = 0.12 }',
          'heritage = { file = "no_such.csv", column = "ratio" }')],
        "parameter_sets[0].heritage.file", ["heritage file 'no_such.csv' not found"]),
    "sobol N not a power of two": (
        [("n_base = 32", "n_base = 30")], "sampling.sobol.n_base",
        ["30 is not a power of two", "16 or 32"]),
    "morris odd levels": (
        [("levels = 4", "levels = 5")], "sampling.morris.levels", ["5 is odd"]),
    "unknown sampler": (
        [('method = "lhs"', 'method = "latin"')], "sampling.monte_carlo.method", ["'latin' is not allowed"]),
    "negative seed": (
        [("seed = 12345", "seed = -1")], "sampling.seed", ["-1 is out of range"]),
    "unknown backend": (
        [("n_jobs = 1", 'n_jobs = 1\nbackend = "spark"')], "run.backend", ["'spark' is not allowed"]),
    "zero workers": (
        [("n_jobs = 1", "n_jobs = 0")], "run.n_jobs", ["expected a positive count or -1"]),
    "percentile above 100": (
        [("percentiles = [50, 84, 95, 97.7, 99]", "percentiles = [50, 120]")], "outputs.percentiles[1]",
        ["120 is out of range"]),
    "unknown channel": (
        [('channels = ["accel", "force", "modal"]', 'channels = ["accel", "forse"]')], "outputs.channels",
        ["['forse'] not allowed (did you mean 'force'?)"]),
    "bad statistic": (
        [('statistic = "P95/50"', 'statistic = "Q95"')], "levels.statistic", ["'Q95' does not parse"]),
    "too few breakpoints": (
        [("max_breakpoints = 8", "max_breakpoints = 1")], "levels.max_breakpoints", ["1 is out of range"]),
    "table where a value belongs": (
        [("n_jobs = 1", "n_jobs = { x = 1 }")], "run.n_jobs", ["expected an integer, got a table"]),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_broken_study_reports_the_key_path(tmp_path, case):
    replacements, key, fragments, *append = CASES[case]
    problems = _problems(_mutated(tmp_path, replacements, append=append[0] if append else ""))
    _has(problems, key, *fragments)


def test_many_problems_are_reported_together(tmp_path):
    path = _mutated(tmp_path, [
        ("points = 200", 'points = "many"'),
        ("damping = 0.02 ", "damping = -0.02 "),
        ("modes = [[900.0, 0.6]]", 'modes_file = "missing.csv"'),
        ('dist = "loguniform"', 'dist = "logunifrom"'),
        ("n_base = 32", "n_base = 100"),
        ('statistic = "P95/50"', 'statistic = "P95/"'),
        ("chunk_size = 128", "chunk_size = 128\nchunksize = 3"),
    ], append='\n[[parameters]]\nname = "x"\ntarget = "unit:BOX-Q.mass[1]"\n'
              'distribution = { dist = "uniform", low = 0.9, high = 1.1 }\n')
    problems = _problems(path)
    _has(problems, "frequency.points", "expected an integer")
    _has(problems, "carrier.damping", "out of range")
    _has(problems, "units[2].modes_file", "not found")
    _has(problems, "parameter_sets[1].distribution", "unknown")
    _has(problems, "sampling.sobol.n_base", "not a power of two")
    _has(problems, "levels.statistic", "does not parse")
    _has(problems, "run.chunksize", "did you mean 'chunk_size'?")
    # the system did not build (bad unit, bad carrier): targets are still checked by name
    _has(problems, "parameters[2].target", "unit 'BOX-Q' is not in the study")
    assert len(problems) == 8
    assert "8 problems" in str(StudyError(problems))


def test_missing_carrier_file_and_bad_targets_together(tmp_path):
    text = (STUDIES / "metop_panel_uq.toml").read_text()
    text = text.replace('file = "data/metop_panel_carrier.json"', 'file = "data/no_such_carrier.json"')
    text = text.replace('target = "unit:*.q[*]"', 'target = "unit:*.q[*]"\nunits = ["MEPED", "EPC-C"]')
    path = tmp_path / "main.toml"
    path.write_text(text)
    shutil.copytree(STUDIES / "heritage", tmp_path / "heritage")
    problems = _problems(path)
    _has(problems, "carrier.file", "carrier file 'data/no_such_carrier.json' not found")
    _has(problems, "parameter_sets[1].units", "['EPC-C'] not in the study", "did you mean 'EPC-")
    assert len(problems) == 2


def test_not_toml_and_not_found(tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text("[study\nname = 1\n")
    (problem,) = _problems(path)
    assert problem.startswith("not valid TOML:") and "line 1" in problem
    missing = tmp_path / "absent.toml"
    assert validate_study(missing) == [f"{str(missing)!r}: study file not found"]


def test_empty_file_lists_the_required_sections(tmp_path):
    path = tmp_path / "empty.toml"
    path.write_text("")
    problems = _problems(path)
    for key in ("frequency", "carrier", "units", "excitation", "parameters", "sampling"):
        assert any(p.startswith(f"{key}: missing") for p in problems), (key, problems)


def test_values_with_units(tmp_path):
    s = load_study(_mutated(tmp_path, [
        ("position_m = [0.55, 0.35]", 'position_m = ["550 mm", "35 cm"]'),
        ("max_frequency_hz = 6000.0", 'max_frequency_hz = "6 kHz"'),
        ("mass_kg = 8.0 ", 'mass_kg = "8000 g" '),
    ]))
    assert s.carrier.metadata["mass_kg"] == 8.0
    assert s.system.carrier.natural_frequency_hz.max() <= 6000.0


def test_plate_force_point(tmp_path):
    s = load_study(_mutated(tmp_path, [], append=(
        "\n[[excitation.forces]]\nname = \"F1\"\nposition_m = [0.6, 0.1]\n"
        "spec = [[20.0, 1.0], [2000.0, 1.0]]\n")))
    kinds = [src.kind for src in s.system.excitation.sources]
    assert kinds == ["base", "force"] and s.system.carrier.force_labels == ("F1",)


def test_groups_from_templates(tmp_path):
    s = load_study(_mutated(tmp_path, [('# group = "{unit}"', 'group = "{unit}"')]))
    groups = dict(s.space.groups)
    assert groups["BOX-A"] == ("BOX-A.f1",)
    assert groups["carrier.stiffness"] == ("carrier.stiffness",)  # ungrouped: a group of its own
    assert s.expected_runs()["sobol"] == 8 * 32 * (s.space.n_groups + 2)  # R = 8 replicates


def test_parameter_set_over_carrier_modes(tmp_path):
    s = load_study(_mutated(tmp_path, [], append=(
        '\n[[parameter_sets]]\ntarget = "carrier.frequency[*]"\nmodes = [1, 3]\n'
        'distribution = { dist = "lognormal", median = 1.0, cov = 0.02 }\n')))
    assert s.parameter_targets["carrier.f3"].modes == (2,)
    assert "carrier.f2" not in s.space.names


@pytest.mark.parametrize("name", ["quick.toml", "metop_panel_uq_plate.toml"])
def test_every_unknown_key_suggestion_is_a_real_key(name):
    # the docs list every key; each section name in the shipped files is documented
    doc = _study_docs()
    text = (STUDIES / name).read_text()
    for section in set(re.findall(r"^\[+([a-z_.]+)\]+", text, flags=re.M)):
        assert f"[{section}]" in doc or f"[[{section}]]" in doc, section


def test_minimal_example_of_the_docs_loads(tmp_path):
    doc = _study_docs()
    block = doc.split("## A minimal study")[1].split("```toml\n")[1].split("```")[0]
    path = tmp_path / "minimal.toml"
    path.write_text(block)
    s = load_study(path)
    assert s.space.names == ("BOX.f1", "BOX.f2") and s.designs["monte_carlo"].method == "lhs"
    assert s.system.carrier.natural_frequency_hz.max() <= 6000.0  # default 3 x max_hz


def test_every_key_is_documented():
    from impmob_uq.study import config_params, config_system

    doc = _study_docs()
    keys = set()
    for mod, names in ((config_system, ("_FREQ_KEYS", "_CARRIER_KEYS", "_UNIT_KEYS", "_EXC_KEYS",
                                        "_FORCE_KEYS", "_SEGMENT_KEYS", "_POINT_KEYS")),
                       (config_params, ("_SET_KEYS", "_HERITAGE_KEYS"))):
        for n in names:
            keys.update(getattr(mod, n))
    missing = sorted(k for k in keys if f"`{k}`" not in doc and f"{k} =" not in doc)
    assert not missing


def test_every_key_of_the_other_kinds_is_documented():
    from impmob_uq.study import config_kinds

    doc = _study_docs()
    keys = set()
    for n in ("TWO_DOF_KEYS", "_RATIO_KEYS", "_FRF_KEYS", "FE_KEYS", "_PANEL_KEYS", "_ANALYSIS_KEYS",
              "_FE_UNITS_KEYS", "_FE_UNIT_KEYS", "_SWEEP_KEYS"):
        keys.update(getattr(config_kinds, n))
    assert not sorted(k for k in keys if f"`{k}`" not in doc and f"[{k}]" not in doc and f".{k}]" not in doc)


@pytest.mark.parametrize("source", [FE_STUDY, TWO_DOF])
def test_fuzzed_files_of_the_other_kinds_raise_only_study_error(tmp_path, source):
    key_path = re.compile(r"^(not valid TOML: |[A-Za-z_][\w\-]*(\[\d+\])*(\.[A-Za-z_][\w\-]*(\[\d+\])*)*: )")
    path = tmp_path / source.name
    for text, old, new in _fuzz_variants(source.read_text(), 40, seed=3):
        path.write_text(text)
        try:
            load_study(path)
        except StudyError as exc:
            for p in exc.problems:
                assert key_path.match(p), (old, new, p)
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"{type(exc).__name__} for {old!r} -> {new!r}: {exc}")


def _fuzz_variants(text: str, n: int, seed: int):
    """Broken variants of a study file: one line changed at random per variant."""
    rng = np.random.default_rng(seed)
    lines = text.splitlines()
    editable = [i for i, ln in enumerate(lines) if re.match(r"^\s*[A-Za-z_]+\s*=", ln)]
    edits = [
        lambda k, v: f"{k} = -{v.strip()}" if v.strip()[:1].isdigit() else f"{k} = -1",
        lambda k, v: f"{k} = 0",
        lambda k, v: f'{k} = "{v.strip()}x"',
        lambda k, v: f"{k} = true",
        lambda k, v: f"{k} = []",
        lambda k, v: f"{k} = {{ a = 1 }}",
        lambda k, v: f"{k}x = {v}",
        lambda k, v: "",
        lambda k, v: f"{k} = [[1, 2], [0, -1]]",
        lambda k, v: f'{k} = "1e400 Hz"',
    ]
    for _ in range(n):
        i = int(rng.choice(editable))
        key, _, value = lines[i].partition("=")
        new = edits[int(rng.integers(len(edits)))](key.strip(), value.split("#")[0])
        yield "\n".join(lines[:i] + [new] + lines[i + 1:]) + "\n", lines[i], new


@pytest.mark.parametrize("source", [QUICK, STUDIES / "metop_panel_uq_plate.toml", DATA / "study_table.toml"])
def test_fuzzed_files_never_raise_anything_but_study_error(tmp_path, source):
    path = tmp_path / source.name
    for name in ("study_table_modes.csv", "study_table_compliance.csv", "study_unit_modes.csv",
                 "study_input_psd.csv"):
        shutil.copy(DATA / name, tmp_path / name)
    shutil.copytree(STUDIES / "heritage", tmp_path / "heritage")
    key_path = re.compile(r"^(not valid TOML: |[A-Za-z_][\w\-]*(\[\d+\])?(\.[A-Za-z_][\w\-]*(\[\d+\])?)*: )")
    for text, old, new in _fuzz_variants(source.read_text(), 25, seed=len(source.name)):
        path.write_text(text)
        try:
            load_study(path)
        except StudyError as exc:
            assert exc.problems, (old, new)
            for p in exc.problems:
                assert key_path.match(p), (old, new, p)
        except Exception as exc:  # noqa: BLE001 - the point of the test
            pytest.fail(f"{type(exc).__name__} for {old!r} -> {new!r}: {exc}")


def test_main_study_with_a_stand_in_carrier_file(tmp_path):
    """The main study reads a carrier file with DOFs '<unit>.z' (a plate-made stand-in here)."""
    from impmob_uq.carriers.plate import SimplySupportedPlate
    from impmob_uq.io.carrier_file import write_carrier

    plate_study = load_study(STUDIES / "metop_panel_uq_plate.toml")
    names = [u.name for u in plate_study.system.units]
    xy = [[0.30, 0.25], [0.55, 0.65], [0.85, 0.65], [0.95, 0.20], [0.20, 0.70], [0.45, 0.20],
          [0.70, 0.40], [1.05, 0.75]]
    plate = SimplySupportedPlate.from_first_frequency(1.2, 0.9, 26.8, 116.6)
    carrier = plate.carrier(xy, [f"{n}.z" for n in names], max_frequency_hz=6000.0, damping=0.04,
                            damping_model="hysteretic", n_terms=200)
    write_carrier(tmp_path / "data" / "metop_panel_carrier.json", carrier, {"source": "test stand-in"})
    shutil.copy(STUDIES / "metop_panel_uq.toml", tmp_path / "metop_panel_uq.toml")
    shutil.copytree(STUDIES / "heritage", tmp_path / "heritage")
    s = load_study(tmp_path / "metop_panel_uq.toml")
    assert s.carrier.kind == "file" and s.carrier.metadata == {"source": "test stand-in"}
    assert s.carrier.source == tmp_path / "data" / "metop_panel_carrier.json"
    assert s.space.names == plate_study.space.names
    np.testing.assert_allclose(s.system.carrier.natural_frequency_hz, plate_study.system.carrier.natural_frequency_hz)
    np.testing.assert_allclose(s.system.carrier.mode_shapes, plate_study.system.carrier.mode_shapes)
