"""Sample runner: identical results across backends and n_jobs, kill-and-resume, refusal of a
changed design, failure isolation."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import numpy as np
import pytest

from impmob_uq.errors import InputError
from impmob_uq.paper_data import metop_like_system
from impmob_uq.runner import ChunkStore, Reduction, RunContext, run_design
from impmob_uq.physics.spectral import octave_bands
from impmob_uq.uq.apply import bind

F = np.geomspace(20, 2000, 150)


def _ctx(keep_psd=True):
    s = metop_like_system()
    b = bind(s, ["k", "MEPED.f1", "EPC-A.q", "level"],
             ["carrier.stiffness", "unit:MEPED.frequency[1]", "unit:EPC-A.q[*]", "excitation.level"],
             ["factor", "factor", "value", "offset_db"])
    bands = tuple(map(tuple, octave_bands(20, 2000, 3).edges_hz))
    return RunContext(s, b, F, Reduction(keep_psd=keep_psd, band_edges_hz=bands))


def _values(n=40, seed=0):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(0.8, 1.2, n), rng.uniform(0.9, 1.1, n),
                            rng.uniform(10, 50, n), rng.uniform(-1, 1, n)])


@pytest.fixture(scope="module")
def reference():
    return run_design(_ctx(), _values(), chunk_size=8, n_jobs=1, progress=False)


def test_reduced_outputs_match_a_direct_solve(reference):
    # rms of sample 3 from the runner == rms of the same sample solved alone and scaled by its
    # input level (+x dB -> PSD x 10^(x/10), rms x 10^(x/20))
    from impmob_uq.solver import solve
    from impmob_uq.uq.apply import apply_samples

    ctx = _ctx()
    v = _values()[3:4]
    sysb, scale = apply_samples(ctx.system, ctx.bindings, v)
    r = solve(sysb, F, check_truncation=False)
    np.testing.assert_allclose(reference.rms[3], r.grms()[0] * np.sqrt(scale[0]), rtol=1e-12)
    assert scale[0] == pytest.approx(10 ** (v[0, 3] / 10))
    # band mean squares add up to the total mean square of the bands' span (trapezoid rule)
    ms = reference.band_ms[3].astype(float).sum(axis=0)
    total = (reference.rms[3, reference.band_channels]) ** 2
    assert np.allclose(ms, total, rtol=1e-5)  # float32 storage; the 1/3-octaves tile 17.8 Hz-2.24 kHz


def test_n_jobs_and_backends_give_identical_results(reference):
    r2 = run_design(_ctx(), _values(), chunk_size=8, n_jobs=2, backend="loky", progress=False)
    assert np.array_equal(r2.rms, reference.rms)
    assert np.array_equal(r2.psd, reference.psd)
    assert np.array_equal(r2.band_ms, reference.band_ms)
    r3 = run_design(_ctx(), _values(), chunk_size=5, n_jobs=1, progress=False)  # other chunking
    assert np.array_equal(r3.rms, reference.rms)


@pytest.mark.slow
def test_dask_local_cluster_identical(reference):
    # the runner's own LocalCluster (2 single-threaded worker processes): identical numbers. Its
    # start is waited for up to DASK_START_TIMEOUT_S (120 s), so a loaded machine only makes it slow
    pytest.importorskip("dask.distributed")
    r = run_design(_ctx(), _values(), chunk_size=8, n_jobs=2, backend="dask", progress=False)
    assert r.backend == "dask"
    assert np.array_equal(r.rms, reference.rms)
    assert np.array_equal(r.psd, reference.psd)


@pytest.fixture(scope="module")
def threaded_cluster():
    """A LocalCluster of 2 single-threaded in-process workers, waited for explicitly (timeouts
    of 120 s, so that a slow start under load is not a failure; if it is, the message says what)."""
    distributed = pytest.importorskip("dask.distributed")
    import dask

    with dask.config.set({"distributed.comm.timeouts.connect": "120s"}):
        try:
            cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                                               dashboard_address=None)
        except (OSError, TimeoutError, RuntimeError) as exc:
            pytest.fail(f"Dask LocalCluster (2 in-process workers) did not start: {type(exc).__name__}: {exc}")
        client = distributed.Client(cluster, timeout=120)
        try:
            client.wait_for_workers(2, timeout=120)
        except TimeoutError:
            client.close()
            cluster.close()
            pytest.fail("Dask LocalCluster: 2 workers did not register with the scheduler within 120 s")
    yield cluster
    client.close(timeout=30)
    cluster.close(timeout=30)


@pytest.mark.slow
def test_dask_scheduler_address_identical(reference, threaded_cluster):
    # a running scheduler given by address: reachable for the preflight, identical numbers
    from impmob_uq.runner import check_backend

    addr = threaded_cluster.scheduler_address
    info = check_backend("dask", 2, addr, timeout_s=5)
    assert (info.backend, info.scheduler_address) == ("dask", addr)
    r = run_design(_ctx(), _values(), chunk_size=8, n_jobs=2, backend="dask", scheduler_address=addr,
                   progress=False)
    assert r.backend == "dask"
    assert np.array_equal(r.rms, reference.rms)
    assert np.array_equal(r.band_ms, reference.band_ms)


def test_dask_cluster_start_timeout_names_what_timed_out(monkeypatch):
    # a LocalCluster whose workers do not come up in time (simulated: distributed raises its
    # TimeoutError): a RuntimeError that says which cluster, how many workers and which timeout,
    # not distributed's bare "Cluster failed to start"
    distributed = pytest.importorskip("dask.distributed")

    def slow_start(*args, **kwargs):
        raise TimeoutError("Worker failed to start")

    monkeypatch.setattr(distributed, "LocalCluster", slow_start)
    with pytest.raises(RuntimeError, match=r"Dask LocalCluster: 2 worker processes did not start and register "
                                           r"with the scheduler within 120 s .*Worker failed to start"):
        run_design(_ctx(), _values(8), chunk_size=8, n_jobs=2, backend="dask", progress=False)


@pytest.mark.slow
def test_kill_and_resume_equals_uninterrupted(tmp_path, reference):
    store_dir = tmp_path / "chunks"
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {os.path.dirname(__file__)!r})
        import numpy as np
        import test_runner as T
        from impmob_uq import runner
        from impmob_uq.runner import executor
        orig = executor.evaluate_chunk
        def slow(*a, **k):
            time.sleep(0.4)
            return orig(*a, **k)
        executor.evaluate_chunk = slow
        runner.run_design(T._ctx(), T._values(), chunk_size=4, n_jobs=1, progress=False,
                          store=runner.ChunkStore({str(store_dir)!r}))
    """)
    proc = subprocess.Popen([sys.executable, "-c", script])
    deadline = time.time() + 60
    while time.time() < deadline and len(list(store_dir.glob("chunk_*.npz"))) < 3:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    n_done = len(list(store_dir.glob("chunk_*.npz")))
    assert 3 <= n_done < 10  # killed part-way through the 10 chunks
    r = run_design(_ctx(), _values(), chunk_size=4, n_jobs=1, progress=False, store=ChunkStore(store_dir), resume=True)
    assert r.n_chunks_computed == 10 - n_done  # only the missing chunks were computed
    assert np.array_equal(r.rms, reference.rms)
    assert np.array_equal(r.psd, reference.psd)


def test_resume_refuses_a_changed_design(tmp_path):
    store = ChunkStore(tmp_path / "c")
    run_design(_ctx(), _values(8), chunk_size=4, progress=False, store=store)
    with pytest.raises(InputError, match=r"computed for a different study, sample design or settings"):
        run_design(_ctx(), _values(8, seed=1), chunk_size=4, progress=False, store=store, resume=True)
    with pytest.raises(InputError, match=r"changed: .*chunk_size"):
        run_design(_ctx(), _values(8), chunk_size=2, progress=False, store=store, resume=True)


def test_failed_sample_is_isolated_and_reported(reference):
    v = _values()[:16].copy()
    v[5, 1] = -1.0  # a negative frequency factor: unphysical, the solve of that sample fails
    r = run_design(_ctx(), v, chunk_size=8, progress=False)
    assert [f[0] for f in r.failures] == [5]
    assert "natural_frequency_hz: value -253.0" in r.failures[0][1]
    assert np.all(np.isnan(r.rms[5]))
    good = np.delete(np.arange(16), 5)
    np.testing.assert_array_equal(r.rms[good], reference.rms[good])  # neighbours unaffected
    with pytest.raises(InputError, match="natural_frequency_hz: value -253.0"):
        run_design(_ctx(), v, chunk_size=8, progress=False, fail_fast=True)


def test_progress_bar(capsys):
    run_design(_ctx(False), _values(8), chunk_size=4, progress=True)
    err = capsys.readouterr().err
    assert "8/8 samples" in err and "/s" in err and "s left" in err


def test_bad_runner_settings():
    with pytest.raises(InputError, match=r"run.backend = 'spark'"):
        run_design(_ctx(), _values(4), backend="spark", progress=False)
    with pytest.raises(InputError, match=r"run.n_jobs = 0"):
        run_design(_ctx(), _values(4), n_jobs=0, progress=False)
    with pytest.raises(InputError, match=r"sample values: shape \(4, 3\)"):
        run_design(_ctx(), _values(4)[:, :3], progress=False)


@pytest.mark.slow  # ~5 s: starting the loky workers
def test_parallel_run_stopped_early_gives_no_joblib_warning(tmp_path, monkeypatch):
    # Ctrl-C arriving while the runner handles a finished chunk (here: raised by the chunk write)
    # used to leave joblib's result generator to the garbage collector, which then warned
    # "UserWarning: N tasks which were still being processed by the workers have been cancelled";
    # the runner now closes the generator itself: no warning, the KeyboardInterrupt goes through
    import gc
    import warnings

    def interrupted(self, res):
        raise KeyboardInterrupt

    monkeypatch.setattr(ChunkStore, "write", interrupted)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(KeyboardInterrupt):
            run_design(_ctx(False), _values(), chunk_size=2, n_jobs=2, progress=False,
                       store=ChunkStore(tmp_path / "c"))
        gc.collect()
    assert [str(w.message) for w in caught if issubclass(w.category, UserWarning)] == []


@pytest.mark.slow
@pytest.mark.parametrize("backend", [["-j", "2"], ["--backend", "dask", "-j", "2"]], ids=["loky", "dask"])
def test_interrupt_during_a_parallel_run_is_quiet(tmp_path, backend):
    # Ctrl-C (SIGINT to the whole process group, as a terminal sends it) while 2 workers run the
    # Monte Carlo chunks: exit 130, the CLI's one-line message, no joblib UserWarning ("N tasks
    # which were still being processed by the workers have been cancelled"), no traceback (from
    # the Dask workers, from a chunk write cut by the signal), and no half-written results folder
    if "dask" in backend:
        pytest.importorskip("dask.distributed")
    out = tmp_path / "results"
    p = subprocess.Popen(
        [sys.executable, "-m", "impmob_uq.cli", "run", "quick", *backend, "--n-mc", "8000", "--no-report",
         "-o", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path, start_new_session=True)
    deadline = time.time() + 180
    while time.time() < deadline and p.poll() is None and not list(out.glob(".quick.chunks/monte_carlo/chunk_*")):
        time.sleep(0.02)
    assert p.poll() is None, "the run ended before it could be interrupted"
    time.sleep(0.3)  # a few chunks in flight
    os.killpg(p.pid, signal.SIGINT)
    stdout, stderr = p.communicate(timeout=120)
    assert p.returncode == 130, stderr
    assert "UserWarning" not in stderr, stderr
    assert "Traceback" not in stderr, stderr
    assert "interrupted" in stderr
    assert not [q for q in out.iterdir() if q.name.endswith(".partial")] if out.exists() else True
    assert not (out / "quick").exists()


def test_ctrl_c_during_a_chunk_write_leaves_a_whole_chunk(tmp_path, monkeypatch, reference):
    # SIGINT arriving inside np.savez used to surface as "ValueError: Can't close the ZIP file"
    # (numpy's cleanup) with a traceback; the write now finishes, then KeyboardInterrupt is raised
    from impmob_uq.runner import store as store_mod

    real_fsync = os.fsync

    def fsync_interrupted(fd):
        os.kill(os.getpid(), signal.SIGINT)  # Ctrl-C in the middle of the write
        real_fsync(fd)

    monkeypatch.setattr(store_mod.os, "fsync", fsync_interrupted)
    st = ChunkStore(tmp_path / "c")
    with pytest.raises(KeyboardInterrupt):
        run_design(_ctx(), _values(), chunk_size=8, progress=False, store=st)
    monkeypatch.setattr(store_mod.os, "fsync", real_fsync)
    assert sorted(p.name for p in st.folder.iterdir()) == ["chunk_00000.npz", "manifest.json"]
    np.testing.assert_array_equal(st.read(0).rms, reference.rms[:8])  # the chunk is whole


@pytest.mark.slow  # starts a Dask LocalCluster
def test_dask_cluster_does_not_need_port_8787(tmp_path):
    """Another cluster (or any program) on the default dashboard port 8787 made the runner's
    LocalCluster warn "Port 8787 is already in use ... Hosting the HTTP server on port N instead"
    (seen in CI); the scheduler's HTTP server now takes a free loopback port and no dashboard. With
    warnings as errors (pyproject), the warning would fail this test."""
    pytest.importorskip("dask.distributed")
    import socket

    held = socket.socket()
    try:
        held.bind(("0.0.0.0", 8787))
        held.listen()
    except OSError:
        pass  # already taken by someone else: the condition under test holds anyway
    try:
        ref = run_design(_ctx(False), _values(8), chunk_size=4, n_jobs=1, progress=False)
        got = run_design(_ctx(False), _values(8), chunk_size=4, n_jobs=2, backend="dask", progress=False)
    finally:
        held.close()
    np.testing.assert_array_equal(got.rms, ref.rms)


def _sigint_disposition_after_quiet(_):
    from impmob_uq.runner.executor import quiet_worker_sigint

    quiet_worker_sigint()
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_workers_ignore_sigint_from_their_first_task_and_the_main_process_does_not():
    # a loky worker caught by Ctrl-C between two tasks printed a KeyboardInterrupt traceback from
    # loky's loop (1 run in ~14 of test_interrupt_during_a_parallel_run_is_quiet): every worker
    # task now starts with quiet_worker_sigint, which ignores SIGINT in worker processes only
    from joblib import Parallel, delayed

    from impmob_uq.runner.executor import quiet_worker_sigint

    before = signal.getsignal(signal.SIGINT)
    quiet_worker_sigint()
    assert signal.getsignal(signal.SIGINT) is before  # the main process keeps its handler
    assert Parallel(n_jobs=2, backend="loky")(delayed(_sigint_disposition_after_quiet)(i) for i in range(4)) == [True] * 4
