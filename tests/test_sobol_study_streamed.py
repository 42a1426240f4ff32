"""A study's Sobol' design streamed (``[sampling.sobol] streamed = true``, issue 15 item 4):
from the study file and the CLI to the results folder.

Oracle: the in-memory path of the same study (``run_design`` + ``summaries.sobol_tables``, whose
estimators equal SALib's to 1e-12, tests/test_sobol.py): every Sobol' table of the streamed run
equals it to 1e-12 (the same sums in another order: differences of a few ulps, 1e-14 measured),
with the same columns, row order and labels. The streamed numbers are also the same bits for
n_jobs = 1 and 2 and after an interrupted run resumed from its chunks (the sums are fed chunk by
chunk in design order whatever the backend: tests/test_runner_streaming.py for the runner).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from impmob_uq import load_study
from impmob_uq.errors import InputError, SolverError
from impmob_uq.runner import executor, streaming
from impmob_uq.runner.store import ChunkStore
from impmob_uq.study.run import run_study

ROOT = Path(__file__).resolve().parents[1]
QUICK = (ROOT / "studies" / "quick.toml").read_text()
SOBOL_TABLES = ("sobol_rms", "sobol_bands", "sobol_second_order", "sobol_convergence", "summary")


def _study_text(*, second=True, replicates=3, streamed=False, blocks=5, extra=""):
    """studies/quick.toml (8 parameters, 200 frequencies, 3 units) with its Sobol' design only."""
    text = re.sub(r"\[sampling\.monte_carlo\]\nmethod = \"lhs\"\nn = 64\n", "", QUICK)
    text = re.sub(r"\[sampling\.morris\]\ntrajectories = 8\nlevels = 4\n", "", text)
    sob = f"[sampling.sobol]\nn_base = 32\nsecond_order = {str(second).lower()}\n"
    sob += f"replicates = {replicates}\n" if replicates > 1 else "interval = \"bootstrap\"\n"
    if streamed:
        sob += f"streamed = true\nblocks_per_chunk = {blocks}\n"
    text = text.replace("[sampling.sobol]\nn_base = 32\n", sob + extra)
    assert sob in text and "[sampling.monte_carlo]" not in text
    return text.replace('name = "quick"', 'name = "quick_sobol"')


def _assert_tables_close(a: pd.DataFrame, b: pd.DataFrame, atol: float, name: str):
    assert list(a.columns) == list(b.columns), name
    assert a.shape == b.shape, name
    for c in a.columns:
        if pd.api.types.is_numeric_dtype(a[c]) and not pd.api.types.is_bool_dtype(a[c]):
            x, y = a[c].to_numpy(float), b[c].to_numpy(float)
            assert np.array_equal(np.isnan(x), np.isnan(y)), (name, c)
            ok = ~np.isnan(x)
            assert np.max(np.abs(x[ok] - y[ok]), initial=0.0) <= atol, (name, c, np.max(np.abs(x[ok] - y[ok])))
        else:
            assert a[c].astype(str).tolist() == b[c].astype(str).tolist(), (name, c)


def _assert_same_bits(a, b):
    for key in SOBOL_TABLES:
        if key in a.tables:
            assert a.tables[key].equals(b.tables[key]), key
        else:
            assert key not in b.tables


@pytest.mark.parametrize("second, replicates, grouped", [(True, 3, False), (False, 1, False), (True, 1, True)],
                         ids=["second_order_replicates", "bootstrap", "groups"])
def test_streamed_tables_equal_the_in_memory_path(second, replicates, grouped):
    """sobol_rms (S1, ST, half-widths, flags of every channel), sobol_bands (every 1/3-octave band
    of every interface channel), sobol_second_order (S2 of every unit acceleration) and
    sobol_convergence (N = 16, 32): equal to the in-memory tables to 1e-12; the per-sample tables
    are not written, and the note and the manifest say so. Also for group indices (the unit
    frequency factors in groups named by their unit)."""

    def text(**kw):
        t = _study_text(second=second, replicates=replicates, **kw)
        return t.replace('name = "{unit}.f1"\n', 'name = "{unit}.f1"\ngroup = "{unit}"\n', 1) if grouped else t

    ref = run_study(load_study(text()), quiet=True)
    got = run_study(load_study(text(streamed=True)), quiet=True)
    if grouped:
        assert "BOX-A" in set(ref.tables["sobol_rms"]["parameter"])
    expected = {"sobol_rms", "sobol_bands", "sobol_convergence"} | ({"sobol_second_order"} if second else set())
    assert expected <= set(ref.tables)
    for key in sorted(expected) + ["summary"]:
        _assert_tables_close(ref.tables[key], got.tables[key], 1e-12, key)
    assert {"design_sobol", "samples_rms_sobol"} <= set(ref.tables)
    assert not {"design_sobol", "samples_rms_sobol"} & set(got.tables)
    assert set(got.tables) == set(ref.tables) - {"design_sobol", "samples_rms_sobol"}
    assert ref.notes[0] == got.notes[0]  # the intervals' note: same kind, same label
    assert "not written" in got.notes[-1] and "samples_rms_sobol.csv" in got.notes[-1]
    d = got.manifest["designs"]["sobol"]
    rows = 32 * (2 * 8 + 2 if second else 8 + 2)
    assert d["streamed"] is True and d["rows"] == rows and d["chunk_rows"] == 5 * rows // 32
    assert d["not_written"] == ["design_sobol.csv", "samples_rms_sobol.csv"]
    if replicates > 1:  # the same independently scrambled replicates (seeds) as the in-memory path
        assert d["replicate_seeds"] == ref.manifest["designs"]["sobol"]["replicate_seeds"]


def test_resume_after_an_interrupted_run_gives_the_same_bits(tmp_path, monkeypatch):
    """Ctrl-C after 2 of the 7 chunks are stored (a KeyboardInterrupt from the store): the resumed
    run reads those 2 back, computes the other 5 and gives tables equal bit for bit to an
    uninterrupted run's."""
    study = load_study(_study_text(streamed=True))
    full = run_study(study, quiet=True, chunk_dir=tmp_path / "full")
    write = ChunkStore.write
    calls = {"n": 0}

    def interrupted(self, res):
        if calls["n"] == 2:
            raise KeyboardInterrupt
        calls["n"] += 1
        write(self, res)

    monkeypatch.setattr(ChunkStore, "write", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_study(study, quiet=True, chunk_dir=tmp_path / "chunks")
    monkeypatch.setattr(ChunkStore, "write", write)
    assert len(list((tmp_path / "chunks" / "sobol").glob("chunk_*.npz"))) == 2
    resumed = run_study(study, quiet=True, chunk_dir=tmp_path / "chunks", resume=True)
    run = resumed.runs["sobol"]
    assert (run.n_chunks_read, run.n_chunks_computed) == (2, 5)  # 576 rows / 90 per chunk
    _assert_same_bits(full, resumed)
    assert resumed.manifest == full.manifest


def test_resume_refuses_chunks_of_another_design(tmp_path):
    """Chunks of N = 32 are not mixed into a run of N = 64 (--n-sobol): InputError naming the change."""
    study = load_study(_study_text(streamed=True, replicates=1))
    run_study(study, quiet=True, chunk_dir=tmp_path)
    with pytest.raises(InputError, match="refusing to mix"):
        run_study(study, quiet=True, chunk_dir=tmp_path, resume=True, n_sobol=64)


@pytest.mark.slow
def test_n_jobs_do_not_change_the_bits():
    """Two loky workers (chunks finishing out of order, buffered) give the bits of one process."""
    study = load_study(_study_text(streamed=True, blocks=3))
    one = run_study(study, quiet=True, n_jobs=1)
    two = run_study(study, quiet=True, n_jobs=2, backend="loky")
    assert two.run_info["n_jobs"] == 2
    _assert_same_bits(one, two)


def test_failed_samples_give_the_in_memory_note_and_failures_table(monkeypatch):
    """A sample whose solve fails (a SolverError for the rows with BOX-A.f1 above 1.25: 18 of the
    576 rows, the value repeats in the Saltelli blocks) stops the sums: the same note table and failures table (design,
    sample, message, parameter values) as the in-memory path, which lists the same rows."""

    def failing(solve_rows):
        def wrapped(ctx, values):
            if np.any(values[:, 2] > 1.25):  # column 2: BOX-A.f1
                raise SolverError("test: BOX-A.f1 > 1.25")
            return solve_rows(ctx, values)
        return wrapped

    monkeypatch.setattr(executor, "_solve_rows", failing(executor._solve_rows))
    monkeypatch.setattr(streaming, "_solve_rows", failing(streaming._solve_rows))
    ref = run_study(load_study(_study_text(replicates=1)), quiet=True)
    got = run_study(load_study(_study_text(replicates=1, streamed=True)), quiet=True)
    assert len(ref.tables["failures"]) == 18
    _assert_tables_close(ref.tables["failures"], got.tables["failures"], 0.0, "failures")
    assert got.tables["sobol_rms"].equals(ref.tables["sobol_rms"])
    assert "not computed" in got.tables["sobol_rms"]["note"].iloc[0]
    assert got.manifest["designs"]["sobol"]["failures"] == len(ref.tables["failures"])


@pytest.mark.parametrize("extra, field", [
    ("target_width = 0.2\n", r"sampling\.sobol\.streamed.*target_width"),
    ("max_n_base = 128\ntop = 2\n", r"sampling\.sobol\.target_width"),
])
def test_streamed_with_the_adaptive_design_is_refused(extra, field):
    with pytest.raises(InputError, match=field):
        load_study(_study_text(streamed=True, extra=extra))


def test_streamed_keys_in_the_wrong_place_are_refused():
    """blocks_per_chunk without streamed, streamed on a Monte Carlo design (not a Saltelli design),
    and a non-boolean streamed: each an InputError naming the field."""
    with pytest.raises(InputError, match=r"sampling\.sobol\.blocks_per_chunk.*only used with streamed"):
        load_study(_study_text(extra="blocks_per_chunk = 4\n"))
    mc = _study_text().replace("[sampling.sobol]",
                               "[sampling.monte_carlo]\nn = 64\nstreamed = true\n\n[sampling.sobol]")
    with pytest.raises(InputError, match=r"sampling\.monte_carlo.*streamed"):
        load_study(mc)
    with pytest.raises(InputError, match=r"sampling\.sobol\.streamed.*true or false"):
        load_study(_study_text().replace("n_base = 32\n", "n_base = 32\nstreamed = \"yes\"\n"))
    with pytest.raises(InputError, match=r"sampling\.sobol\.blocks_per_chunk"):
        load_study(_study_text(streamed=True, blocks=0))


def test_the_million_study_file_describes_the_benchmark_case():
    """studies/metop_panel_sobol_million.toml: 60 parameters, second order, N = 8192, streamed:
    N (2 x 60 + 2) = 999,424 model runs (not run here: see the CLI test with --n-sobol 8)."""
    st = load_study(ROOT / "studies" / "metop_panel_sobol_million.toml")
    d = st.designs["sobol"]
    assert st.space.dimension == 60 and d.n == 8192 and d.streamed and d.options["calc_second_order"]
    assert d.expected_rows(st.space) == 999_424
    assert set(st.designs) == {"sobol"}


@pytest.mark.slow
def test_cli_runs_the_million_study_with_a_small_n(tmp_path, capsys):
    """``impmob-uq run studies/metop_panel_sobol_million.toml --n-sobol 8``: the whole path (study
    file, streamed run with its chunk store, tables, report) into a temporary results root; 976
    model runs. The chunk store is removed once the folder is published."""
    from impmob_uq.cli import main

    rc = main(["run", str(ROOT / "studies" / "metop_panel_sobol_million.toml"), "--n-sobol", "8", "-o",
               str(tmp_path), "-j", "1", "-q"])
    assert rc == 0
    folder = tmp_path / "metop_panel_sobol_million"
    manifest = json.loads((folder / "manifest.json").read_text())
    d = manifest["designs"]["sobol"]
    assert (d["n"], d["rows"], d["streamed"], d["failures"]) == (8, 8 * 122, True, 0)
    files = set(manifest["files"])
    assert {"sobol_rms.csv", "sobol_second_order.csv.gz", "report.md", "summary.csv"} <= files
    assert not any(f.startswith(("design_sobol", "samples_rms_sobol")) for f in files)
    rms = pd.read_csv(folder / "sobol_rms.csv")
    assert len(rms) == 60 * 29  # 60 parameters x 29 rms channels (8 accel, 8 force, 13 modal)
    s2 = pd.read_csv(folder / "sobol_second_order.csv.gz")
    assert sorted(set(s2["channel"])) == sorted(c for c in rms["channel"].unique() if "/accel/" in c)
    assert len(s2) == 8 * 60 * 59 // 2  # every pair j < l of every unit's interface acceleration
    report = (folder / "report.md").read_text()
    assert "samples_rms_sobol.csv are not written" in report
    # and the Sobol' section itself says where its indices come from
    assert "The design was streamed (32 base blocks per chunk)" in report
    assert not (tmp_path / ".metop_panel_sobol_million.chunks").exists()


def test_preflight_of_the_million_study_counts_chunks_not_rows():
    """The streamed preflight of the 999,424-row study: the chunks in flight (2 workers x 2 chunks
    of 3,904 rows, the workers' interpreters counted as 250 MB each) and the Sobol' sums (45 MB):
    0.70 GiB, under 1 GiB (the measured run: about 1.1 GB of processes); the in-memory estimate of
    the same design is 2.9 GiB (the design and every row's outputs), over 2 GiB."""
    from dataclasses import replace

    from impmob_uq.runner import RunContext, check_backend, estimate_run
    from impmob_uq.study.run import _reduction
    from impmob_uq.study.sobol_streamed import streamed_preflight

    st = load_study(ROOT / "studies" / "metop_panel_sobol_million.toml")
    d = st.designs["sobol"]
    ctx = RunContext(st.system, st.bindings(), st.f_hz, _reduction(st, "sobol"))
    est = streamed_preflight(st, d, ctx, check_backend("loky", 2, None), None)
    assert 0.3 * 2**30 < est.memory_bytes < 2**30
    assert est.memory_parts["Sobol' sums"] < 64 * 2**20
    in_memory = estimate_run(ctx, d.expected_rows(st.space), chunk_size=st.run.chunk_size, n_jobs=2, store=False)
    assert in_memory.memory_bytes > 2 * 2**30
    assert replace(d, streamed=False).expected_rows(st.space) == 999_424
