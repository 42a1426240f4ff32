"""Levels and report drawn in worker processes give the same numbers and files (issue 15, item 6).

The post-processing of a study is a pure function of its inputs: the envelopes of each unit
(levels stage) and each section of the report (figures, tables) do not depend on how many
workers draw them. Bit-for-bit equality is the expected result, not a tolerance.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from impmob_uq.study.config import load_study
from impmob_uq.study.levels_stage import compute_levels
from impmob_uq.study.report import build_report
from impmob_uq.study.run import run_study

ROOT = Path(__file__).resolve().parents[1]
FIXTURE = Path(__file__).parent / "data" / "results_fixture"


@pytest.mark.slow
def test_levels_with_two_workers_equal_one():
    study = load_study(ROOT / "studies" / "quick.toml")
    result = run_study(study, quiet=True)
    mc = result.runs["monte_carlo"]
    one = compute_levels(study, mc, result.nominal, n_jobs=1)
    two = compute_levels(study, mc, result.nominal, n_jobs=2)
    assert one.tables.keys() == two.tables.keys()
    for key in one.tables:
        assert one.tables[key].equals(two.tables[key]), key
    assert one.summary.equals(two.summary)
    for key, (spec, note) in one.specs.items():
        other, other_note = two.specs[key]
        assert (spec.frequency_hz == other.frequency_hz).all() and (spec.asd == other.asd).all() and note == other_note
    # the study's summaries run alongside (a thread of this process while the workers derive the
    # envelopes): the same levels, the callable's own value, and its error raised here
    three, value = compute_levels(study, mc, result.nominal, n_jobs=2, alongside=lambda: ("summaries", 42))
    assert value == ("summaries", 42)
    assert three.summary.equals(one.summary)
    for key in one.tables:
        assert one.tables[key].equals(three.tables[key]), key

    def fails():
        raise ValueError("summaries failed")

    with pytest.raises(ValueError, match="summaries failed"):
        compute_levels(study, mc, result.nominal, n_jobs=2, alongside=fails)


@pytest.mark.slow
def test_report_with_two_workers_is_the_same_files(tmp_path):
    a, b = tmp_path / "a" / "fixture", tmp_path / "b" / "fixture"
    shutil.copytree(FIXTURE, a)
    shutil.copytree(FIXTURE, b)
    build_report(a, n_jobs=1)
    build_report(b, n_jobs=2)
    files_a = sorted(p.relative_to(a) for p in a.rglob("*") if p.is_file())
    assert files_a == sorted(p.relative_to(b) for p in b.rglob("*") if p.is_file())
    assert any(p.suffix == ".png" for p in files_a)
    for rel in files_a:
        assert (a / rel).read_bytes() == (b / rel).read_bytes(), rel
