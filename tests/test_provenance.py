"""Provenance of study inputs (issue 13): every shipped number says where it comes from.

* every shipped study (``studies/**/*.toml``) states a known provenance kind for every input,
  and every data file it reads carries its own provenance line;
* the synthetic heritage file is exactly what its generator writes, and says it is synthetic;
* malformed ``source`` keys are errors naming the key path, the value and what is expected;
  missing ones are listed as ``unstated``;
* the results of a run list the inputs in ``provenance.csv`` and in the manifest.
"""

from __future__ import annotations

import importlib.util
import json
import math
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.study.config import StudyError, load_study
from impmob_uq.study.config_provenance import (
    PROVENANCE_KINDS,
    UNSTATED,
    file_provenance,
    parse_provenance,
    provenance_frame,
)

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
SHIPPED = sorted(STUDIES.rglob("*.toml"))
#: loading a study on the adaptive grid solves its nominal and pilot samples on a fine reference grid
#: (about 13 s for bus_bdf): those cases run with the slow tests
_SLOW_LOAD = {p for p in SHIPPED if 'spacing = "adaptive"' in p.read_text()}
SHIPPED_CASES = [pytest.param(p, id=str(p.relative_to(STUDIES)), marks=pytest.mark.slow if p in _SLOW_LOAD else ())
                 for p in SHIPPED]
HERITAGE = STUDIES / "heritage" / "unit_frequency_ratios.csv"
#: keys whose string value names a data file the study reads
FILE_KEYS = ("file", "modes_file", "compliance_file", "psd_file")


def _data_files(node, base: Path, out: list) -> list:
    """Every data file a parsed study names (a FILE_KEYS string that is an existing file)."""
    if isinstance(node, dict):
        for k, v in node.items():
            if k in FILE_KEYS and isinstance(v, str) and (base / v).is_file():
                out.append((base / v).resolve())
            else:
                _data_files(v, base, out)
    elif isinstance(node, list):
        for v in node:
            _data_files(v, base, out)
    return out


def test_there_are_shipped_studies():
    names = {p.name for p in SHIPPED}
    assert {"quick.toml", "metop_panel_uq.toml", "metop_panel_uq_plate.toml", "two_dof.toml",
            "metop_panel_fe.toml"} <= names


@pytest.mark.parametrize("path", SHIPPED_CASES)
def test_every_input_of_a_shipped_study_has_a_provenance(path):
    study = load_study(path)
    assert study.provenance, "no provenance rows"
    bad = [(r.input, r.kind) for r in study.provenance if r.kind not in PROVENANCE_KINDS or not r.provenance.strip()]
    assert not bad, f"{path.name}: inputs without a provenance: {bad}"
    assert "no provenance" not in study.describe()


@pytest.mark.parametrize("path", SHIPPED_CASES)
def test_every_data_file_of_a_shipped_study_has_a_provenance_line(path):
    import tomllib

    config = tomllib.loads(path.read_text())
    files = _data_files(config, path.parent, [])
    for f in files:
        line = file_provenance(f)
        assert line is not None, f"{path.name} reads {f.relative_to(ROOT)}, which has no provenance line"
        assert parse_provenance(line) is not None, f"{f.name}: {line!r} does not start with a provenance kind"
    study = load_study(path)
    listed = {r.value_or_file for r in study.provenance if r.input.endswith("file")}
    for f in files:  # and the study lists each of them as an input
        assert any((path.parent / v).resolve() == f for v in listed), f.name


def test_the_main_study_says_which_inputs_are_the_papers_ours_and_invented():
    # what the README's main-study paragraph says, row by row
    kinds = {r.input: r.kind for r in load_study(STUDIES / "metop_panel_uq.toml").provenance}
    units = ("MEPED", "EPC-A", "EPC-B", "DBU", "SSPA-A", "SSPA-B", "MPU", "HRS")
    assert all(kinds[f"unit {u} modes"] == "paper" for u in units)  # Table 2
    assert all(kinds[f"unit {u} total_mass_kg"] == "assumption" for u in units)
    assert all(kinds[f"unit {u} position_m"] == "assumption" for u in units)
    assert kinds["carrier"] == "fe_model" and kinds["carrier file"] == "fe_model"
    assert kinds["excitation"] == "assumption"
    assert kinds["heritage file"] == "synthetic"
    assert kinds["parameters MEPED.f1 .. HRS.f1 (13)"] == "synthetic"  # fitted to the synthetic file
    assert kinds["parameter input.level"] == "assumption"


# ----------------------------------------------------------------------------- heritage file
def _generator():
    spec = importlib.util.spec_from_file_location("make_ufr", STUDIES / "heritage" / "make_unit_frequency_ratios.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_heritage_file_is_what_its_generator_writes_byte_for_byte():
    assert _generator().make_text().encode("utf-8") == HERITAGE.read_bytes()


def test_heritage_file_says_it_is_synthetic_and_names_no_real_programme():
    text = HERITAGE.read_text()
    assert parse_provenance(file_provenance(HERITAGE))[0] == "synthetic"
    assert "SYNTHETIC" in text and "not anonymised" in text
    assert "Illustrative heritage-style values" not in text  # the old, misleading wording


def test_heritage_statistics_are_those_the_study_comment_states():
    # studies/metop_panel_uq.toml: "median 0.957 ... ML spread 9.1 % ... upper 90 % bound, COV 12.9 %";
    # oracle: numpy on the CSV column, and the chi-square bound s sqrt((n-1)/chi2_{0.10,13}) with
    # chi2_{0.10,13} = 7.0415 (tables of the chi-square distribution)
    import pandas as pd

    x = np.log(pd.read_csv(HERITAGE, comment="#")["f_ratio"].to_numpy(float))
    assert x.size == 14
    assert math.exp(x.mean()) == pytest.approx(0.957, abs=5e-4)
    assert x.std() == pytest.approx(0.091, abs=5e-4)
    sigma_u = x.std(ddof=1) * math.sqrt(13 / 7.0415)
    assert math.sqrt(math.exp(sigma_u**2) - 1) == pytest.approx(0.129, abs=5e-4)


def test_the_recovered_generator_parameters_are_the_documented_ones():
    gen = _generator()
    assert (gen.SEED, gen.N, gen.F_PRED_RANGE_HZ, gen.RATIO_MEDIAN, gen.RATIO_SIGMA_LN) == (
        24, 14, (180.0, 1300.0), 0.96, 0.09)
    assert f"default_rng({gen.SEED})" in HERITAGE.read_text()


# ----------------------------------------------------------------------------- the reader
MINIMAL = """
[study]
name = "prov"

[frequency]
min_hz = 20
max_hz = 2000
points = 60

[carrier]
kind = "plate"
length_x_m = 0.8
length_y_m = 0.6
mass_kg = 8.0
first_frequency_hz = 150.0
{carrier_source}

[[units]]
name = "BOX"
position_m = [0.3, 0.25]
total_mass_kg = 3.0
modes = [[310.0, 1.6], [720.0, 0.6]]
q = 20
{unit_source}

[excitation]
generic = "gevs_qualification"
{exc_source}

[[parameter_sets]]
target = "unit:*.frequency[*]"
{dist}
{param_source}

[sampling]
seed = 1

[sampling.monte_carlo]
n = 8
"""
LOGNORMAL = 'distribution = { dist = "lognormal", median = 1.0, cov = 0.12 }'


def _text(**kw):
    d = dict(carrier_source='source = "synthetic: test panel"',
             unit_source='source = { modes = "paper: Table 2", total_mass_kg = "assumption: test" }',
             exc_source='source = "paper: GEVS"', dist=LOGNORMAL, param_source='source = "assumption: test"')
    d.update(kw)
    return MINIMAL.format(**d)


def test_rows_of_a_study_string_and_table_sources():
    s = load_study(_text())
    rows = {r.input: r for r in s.provenance}
    assert rows["carrier"].kind == "synthetic" and rows["carrier"].provenance == "test panel"
    assert rows["carrier"].value_or_file.startswith("plate 0.8 x 0.6 m, 8 kg, f1 150 Hz")
    assert rows["unit BOX modes"].kind == "paper"
    assert rows["unit BOX modes"].value_or_file == "2 modes 310-720 Hz, effective mass 2.2 kg"  # 1.6 + 0.6 kg
    assert rows["unit BOX total_mass_kg"].value_or_file == "3" and rows["unit BOX total_mass_kg"].kind == "assumption"
    assert rows["excitation"].value_or_file.startswith("gevs_qualification")
    assert rows["parameters BOX.f1 .. BOX.f2 (2)"].kind == "assumption"
    assert list(provenance_frame(s.provenance).columns) == ["input", "value_or_file", "provenance", "kind"]


def test_missing_sources_are_listed_as_unstated_and_named_by_validate():
    s = load_study(_text(carrier_source="", unit_source="", exc_source="", param_source=""))
    assert {r.kind for r in s.provenance} == {UNSTATED}
    assert [r.input for r in s.provenance] == ["carrier", "unit BOX", "excitation", "parameters BOX.f1 .. BOX.f2 (2)"]
    assert "no provenance: carrier, unit BOX, excitation" in s.describe()


@pytest.mark.parametrize("field, value, expect", [
    ("carrier_source", 'source = "pape: Table 2"', "carrier.source: 'pape: Table 2' does not say where"),
    ("carrier_source", 'source = "Table 2"', "carrier.source: 'Table 2' does not say where"),
    ("carrier_source", 'source = "paper:"', "carrier.source: 'paper:' does not say where"),
    ("carrier_source", "source = 3", "carrier.source: expected a string"),
    ("unit_source", 'source = { mdoes = "paper: Table 2" }', "units[0].source.mdoes: 'mdoes' is not a key of this "
                                                              "block (did you mean 'modes'?)"),
    ("unit_source", 'source = { modes = "Table 2" }', "units[0].source.modes: 'Table 2' does not say where 'modes'"),
    ("param_source", 'source = "guess: x"', "parameter_sets[0].source: 'guess: x' does not say where"),
])
def test_a_malformed_source_is_an_error_naming_key_value_and_expected(field, value, expect):
    with pytest.raises(StudyError) as err:
        load_study(_text(**{field: value}))
    (problem,) = err.value.problems
    assert problem.startswith(expect), problem
    if "is not a key" in problem:  # the keys the block has
        assert "expected one of [" in problem and all(f"'{k}'" in problem for k in ("damping", "dof", "modes"))
    else:
        assert "expected" in problem and "'<kind>: <where from>'" in problem and str(list(PROVENANCE_KINDS)) in problem


def test_parse_provenance():
    assert parse_provenance("paper: Table 2") == ("paper", "Table 2")
    assert parse_provenance("fe_model:  CalculiX run ") == ("fe_model", "CalculiX run")
    for bad in ("Paper: Table 2", "paper Table 2", "", None, 3, "synthetic:   "):
        assert parse_provenance(bad) is None


def test_a_heritage_file_without_provenance_line_is_unstated(tmp_path):
    plain = tmp_path / "ratios.csv"
    plain.write_text("\n".join(l for l in HERITAGE.read_text().splitlines() if "provenance" not in l) + "\n")
    dist = 'heritage = { file = "ratios.csv", column = "f_ratio", family = "lognormal" }'
    s = load_study(_text(dist=dist), base_dir=tmp_path)
    (row,) = [r for r in s.provenance if r.input == "heritage file"]
    assert (row.value_or_file, row.kind, row.provenance) == ("ratios.csv", UNSTATED, "")
    assert "heritage file" in s.describe().split("no provenance:")[1]
    (tmp_path / "r2.csv").write_text("# provenance: measured: sine surveys of units A-N\n" + plain.read_text())
    s = load_study(_text(dist=dist.replace("ratios.csv", "r2.csv")), base_dir=tmp_path)
    (row,) = [r for r in s.provenance if r.input == "heritage file"]
    assert (row.kind, row.provenance) == ("measured", "sine surveys of units A-N")


def test_carrier_json_provenance_is_read_from_its_metadata(tmp_path):
    shipped = STUDIES / "data" / "metop_panel_carrier.json"
    assert parse_provenance(file_provenance(shipped))[0] == "fe_model"
    data = json.loads(shipped.read_text())
    del data["metadata"]["provenance"]
    (tmp_path / "c.json").write_text(json.dumps(data))
    assert file_provenance(tmp_path / "c.json") is None


def test_provenance_table_and_manifest_entry_of_a_study():
    from impmob_uq.study import run, summaries

    s = load_study(_text())
    table = summaries.provenance_table(s)
    assert list(table.columns) == ["input", "value_or_file", "provenance", "kind"] and len(table) == len(s.provenance)
    assert run._manifest(s, {}, {}, ())["provenance"] == table.to_dict("records")


@pytest.mark.slow
def test_the_run_lists_the_inputs_in_the_results_and_the_manifest(tmp_path):
    from impmob_uq.io.results import read_results, write_results
    from impmob_uq.study.run import run_study

    s = load_study(_text())
    result = run_study(s, quiet=True)
    table = result.tables["provenance"]
    assert list(table.columns) == ["input", "value_or_file", "provenance", "kind"]
    assert table.to_dict("records") == [r.as_dict() for r in s.provenance]
    assert result.manifest["provenance"] == [r.as_dict() for r in s.provenance]
    folder = write_results(result, tmp_path)
    back = read_results(folder).frame("provenance")
    assert back.fillna("").astype(str).to_dict("records") == table.astype(str).to_dict("records")
    assert json.loads((folder / "manifest.json").read_text())["provenance"] == result.manifest["provenance"]
