"""Parallel sample runner: the coupled solver over a sample design, in chunks.

* The design (``values``, ``(n_samples, n_params)``) is fixed up front; it is split into chunks
  of ``chunk_size`` consecutive rows. Each chunk is one batched solve inside one worker
  (:func:`evaluate_chunk`) and is reduced there (:func:`~impmob_uq.runner.reduction.reduce_psd`):
  rms per channel, band mean squares and, only when asked, the PSDs as float32. Little data
  crosses process boundaries.
* Backends: in-process (``n_jobs=1``), joblib's loky (``n_jobs>1``), or Dask distributed through
  joblib's Dask backend (``backend="dask"``, a scheduler address or a LocalCluster). BLAS is
  pinned to one thread per worker. A chunk's result depends only on its rows, so every backend
  and every ``n_jobs`` gives identical numbers.
* Before anything is allocated or written, the backend is checked
  (:func:`~impmob_uq.runner.preflight.check_backend`) and the memory and disk of the outputs are
  estimated and compared with what is available
  (:func:`~impmob_uq.runner.preflight.check_resources`).
* Durable: with a :class:`~impmob_uq.runner.store.ChunkStore`, each finished chunk is written
  atomically; ``resume=True`` computes only the missing chunks.
* A sample whose solve fails (e.g. a singular interface matrix) is isolated and reported with
  its parameter values; the other samples of the chunk are kept. ``fail_fast=True`` raises.
"""

from __future__ import annotations

import hashlib
import logging
import pickle
import signal
import sys
import threading
import time
import warnings
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ..errors import BackendError, ImpmobError, InputError
from ..physics.refine import refine
from ..progress import Progress
from ..solver import Channels, check_frequency_grid, solve
from ..uq.apply import apply_samples
from .preflight import BACKENDS, check_backend, check_resources, estimate_run
from .reduction import FunctionContext, RunContext, reduce_psd, spectral_weights
from .store import ChunkResult, ChunkStore

__all__ = ["RunResult", "run_design", "evaluate_chunk", "BACKENDS", "DASK_START_TIMEOUT_S"]

#: how long a Dask LocalCluster may take to start its workers [s] (slow on a loaded machine)
DASK_START_TIMEOUT_S = 120.0
#: how long to wait for a Dask scheduler given by address [s]
DASK_CONNECT_TIMEOUT_S = 10.0


# ----------------------------------------------------------------------------- evaluation
def _solve_rows(ctx: RunContext, values: np.ndarray):
    """(psd, mean squares) of the sample rows: the solver applies the PSD scale and adds the
    trapezoid sums while it writes the PSDs (the numbers of ``psd * scale`` and of reduce_psd's sums).

    With ``refine_points = E > 0``: the mean squares are each sample's on the union of the grid and
    E points of its own, by the reduction's rule (:func:`impmob_uq.physics.refine.refine`; one more
    solve of the batch with per-sample frequencies)."""
    batch, scale = apply_samples(ctx.system, ctx.bindings, values)
    red = ctx.reduction
    w = spectral_weights(np.asarray(ctx.f_hz, float), red.band_edges_hz)[0]
    kw = {"include_free": red.include_free, "include_modal": red.include_modal, "check_truncation": False,
          "psd_scale": scale}
    r = solve(batch, ctx.f_hz, mean_square_weights=w, **kw)
    n_refine = getattr(red, "refine_points", 0)
    if not n_refine:
        return r.psd, r.mean_square
    ms = refine(ctx.f_hz, r.psd, lambda fe: solve(batch, fe, **kw).psd, n_refine,
                quadrature=getattr(red, "quadrature", "trapezoid"))[0]
    return r.psd, ms


def evaluate_chunk(ctx: RunContext, index: int, start: int, values: np.ndarray, fail_fast: bool = False) -> ChunkResult:
    """Solve and reduce one chunk of sample rows (runs inside a worker)."""
    t0 = time.perf_counter()
    values = np.asarray(values, dtype=float)
    n = values.shape[0]
    failures = []
    if isinstance(ctx, FunctionContext):
        out = np.asarray(ctx.function(values), dtype=float).reshape(n, -1)
        return ChunkResult(index, start, out, None, None, [], time.perf_counter() - t0)
    ms = None
    try:
        psd, ms = _solve_rows(ctx, values)
    except ImpmobError:
        if fail_fast:
            raise
        psd = None
    if psd is None:  # isolate the failing rows
        psd = np.full((n, len(ctx.f_hz), len(ctx.channels.names)), np.nan)
        ms = np.full((n, len(ctx.channels.names)), np.nan)  # the rows' own mean squares (refined ones too)
        for i in range(n):
            try:
                p_i, m_i = _solve_rows(ctx, values[i:i + 1])
                psd[i], ms[i] = p_i[0], m_i[0]
            except ImpmobError as exc:
                failures.append((start + i, str(exc)))
    rms, band, kept = reduce_psd(ctx, psd, ms)
    return ChunkResult(index, start, rms, band, kept, failures, time.perf_counter() - t0)


_WORKER_CACHE: dict = {}


def quiet_worker_sigint() -> None:
    """In a worker process (loky, Dask; not the main process), ignore SIGINT from its first task on.

    Ctrl-C at a terminal reaches the whole process group; the main process handles it (it cancels
    the run and stops the workers), while a loky worker caught between two tasks would print a
    KeyboardInterrupt traceback from loky's own loop. Called at the start of every worker task."""
    import multiprocessing

    global _SIGINT_QUIET
    if _SIGINT_QUIET or multiprocessing.parent_process() is None:
        return
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
        _SIGINT_QUIET = True


_SIGINT_QUIET = False


def _worker(payload: bytes, key: str, index: int, start: int, values: np.ndarray, fail_fast: bool) -> ChunkResult:
    """Worker entry point: unpickle/prepare the context once per process (cached by fingerprint)."""
    quiet_worker_sigint()
    ctx = _WORKER_CACHE.get(key)
    if ctx is None:
        _WORKER_CACHE.clear()
        ctx = pickle.loads(payload)
        _WORKER_CACHE[key] = ctx
    return evaluate_chunk(ctx, index, start, values, fail_fast)


# ----------------------------------------------------------------------------- run
@dataclass
class RunResult:
    """Reduced outputs of a whole design, in sample order."""

    f_hz: np.ndarray
    channels: Channels
    rms: np.ndarray  # (N, n_channels)
    band_ms: np.ndarray | None
    band_channels: np.ndarray
    psd: np.ndarray | None
    psd_channels: np.ndarray
    failures: list
    seconds_compute: float
    seconds_wall: float
    n_chunks_computed: int
    backend: str
    n_jobs: int

    @property
    def failed(self) -> np.ndarray:
        m = np.zeros(self.rms.shape[0], dtype=bool)
        m[[f[0] for f in self.failures]] = True
        return m


def _chunks(n: int, chunk_size: int):
    return [(i, s, min(s + chunk_size, n)) for i, s in enumerate(range(0, n, chunk_size))]


def _design_key(ctx, values: np.ndarray, fingerprint_extra: str) -> str:
    """Fingerprint of context + design, hashing the rows in place (no copy of the design)."""
    h = hashlib.sha256()
    step = 65536
    for a in range(0, values.shape[0], step):
        h.update(np.ascontiguousarray(values[a:a + step]).data)
    return hashlib.sha256((ctx.fingerprint() + fingerprint_extra).encode() + h.digest()).hexdigest()


def run_design(
    ctx: RunContext,
    values,
    *,
    chunk_size: int = 64,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler_address: str | None = None,
    store: ChunkStore | None = None,
    resume: bool = False,
    progress: bool = True,
    fail_fast: bool = False,
    fingerprint_extra: str = "",
    check_memory: bool = True,
) -> RunResult:
    """Run the coupled solver over every row of ``values`` and gather the reduced outputs.

    Parameters
    ----------
    ctx : RunContext
    values : (n_samples, n_params) physical parameter values (a SampleDesign's ``values``)
    chunk_size : rows per batched solve
    n_jobs : workers (1 = in-process)
    backend : "loky" (default), "sequential" or "dask" (joblib's Dask backend;
        ``scheduler_address`` connects to a running scheduler, else a LocalCluster with ``n_jobs``
        single-threaded workers)
    store, resume : durable chunk folder and whether to reuse its finished chunks
    fail_fast : raise on the first failed sample instead of reporting it
    fingerprint_extra : e.g. the study file hash and design fingerprint, so that a changed study
        is detected on resume
    check_memory : refuse (ResourceError) outputs larger than the memory available, before
        anything is allocated

    Raises
    ------
    InputError
        Bad values or settings; :class:`~impmob_uq.errors.BackendError` for a backend that cannot
        start; :class:`~impmob_uq.errors.ResourceError` for outputs that would not fit.
    """
    values = np.asarray(values, dtype=float)
    n_params = values.shape[1] if ctx.n_params is None and values.ndim == 2 else ctx.n_params
    if values.ndim != 2 or values.shape[1] != n_params:
        raise InputError(f"sample values: shape {values.shape}; expected (n_samples, {n_params})")
    if int(chunk_size) < 1:
        raise InputError(f"run.chunk_size: {chunk_size!r}; expected an integer >= 1")
    # 1. before any work: the backend can start (scheduler reachable, Dask installed) ...
    info = check_backend(backend, n_jobs, scheduler_address, timeout_s=DASK_CONNECT_TIMEOUT_S)
    n_jobs = info.n_jobs
    check_frequency_grid(ctx.f_hz)
    n = values.shape[0]
    # ... and the outputs fit in memory and the chunks on disk (nothing allocated yet)
    if check_memory:
        est = estimate_run(ctx, n, chunk_size=int(chunk_size), n_jobs=n_jobs, include_design=False,
                           include_summaries=False, store=store is not None, label="sample run")
        check_resources(est, results_root=None if store is None else store.folder)
    t_wall = time.perf_counter()
    chunks = _chunks(n, int(chunk_size))
    key = _design_key(ctx, values, fingerprint_extra)
    done: set[int] = set()
    if store is not None:
        done = store.prepare(key, n, int(chunk_size), resume)
    todo = [c for c in chunks if c[0] not in done]
    bar = Progress(n, label="samples", enabled=progress)
    if done:
        bar.update(sum(c[2] - c[1] for c in chunks if c[0] in done))
    red = ctx.reduction
    out: dict = {}  # result arrays, allocated at the first chunk and filled in place (no concatenation)
    failures: list = []
    seconds = [0.0]

    def place(res: ChunkResult):
        if not out:
            out["rms"] = np.empty((n, res.rms.shape[1]))
            if res.band_ms is not None:
                out["band"] = np.empty((n,) + res.band_ms.shape[1:], dtype=np.float32)
            if res.psd is not None:
                out["psd"] = np.empty((n,) + res.psd.shape[1:], dtype=np.float32)
        sl = slice(res.start, res.start + res.rms.shape[0])
        out["rms"][sl] = res.rms
        if res.band_ms is not None:
            out["band"][sl] = res.band_ms
        if res.psd is not None:
            out["psd"][sl] = res.psd
        failures.extend(res.failures)
        seconds[0] += res.seconds

    def collect(res: ChunkResult):
        if store is not None:
            store.write(res)
        place(res)
        bar.update(res.rms.shape[0])

    if info.backend == "sequential" or not todo:
        for i, a, b in todo:
            collect(evaluate_chunk(ctx, i, a, values[a:b], fail_fast))
    else:
        payload = pickle.dumps(ctx, protocol=4)
        _run_parallel(payload, key, todo, values, info, fail_fast, collect)
    if store is not None:
        for i in sorted(done):
            place(store.read(i))
    failures = sorted(failures)
    if failures and progress:
        sys.stderr.write(f"warning: {len(failures)} of {n} samples failed (reported in the results)\n")
    return RunResult(
        f_hz=np.asarray(ctx.f_hz),
        channels=ctx.channels,
        rms=out["rms"] if out else np.empty((0, len(ctx.channels.names))),
        band_ms=out.get("band"),
        band_channels=ctx.channel_subset(red.band_quantities),
        psd=out.get("psd"),
        psd_channels=ctx.channel_subset(red.psd_quantities),
        failures=failures,
        seconds_compute=float(seconds[0]),
        seconds_wall=time.perf_counter() - t_wall,
        n_chunks_computed=len(todo),
        backend=info.backend,
        n_jobs=int(n_jobs),
    )


# ----------------------------------------------------------------------------- parallel
#: joblib's warning when a result generator is closed before the end: expected when a run is
#: interrupted (Ctrl-C) or stops at an error, and then only noise on the console
_EARLY_EXIT_WARNING = r".*(tasks which were still being processed|tasks have been successfully executed)"


def _consume(gen, collect) -> None:
    """Feed every result of a joblib generator to ``collect``; on any exception (Ctrl-C, a failed
    chunk, a failed write) close the generator here, cancelling the remaining tasks, without
    joblib's "tasks ... have been cancelled" UserWarning, and re-raise."""
    try:
        for res in gen:
            collect(res)
    except BaseException:
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=_EARLY_EXIT_WARNING, category=UserWarning)
            try:
                gen.close()
            except Exception:  # noqa: BLE001 - the original exception is the one to report
                pass
        raise


def _run_parallel(payload, key, todo, values, info, fail_fast, collect):
    tasks = ((_worker, (payload, key, i, a, values[a:b], fail_fast)) for i, a, b in todo)
    _run_tasks(tasks, payload, info, collect)


def _run_tasks(tasks, payload, info, collect):
    """Run ``(function, args)`` tasks on the loky or Dask backend of ``info`` (the context
    ``payload`` scattered once to Dask workers), feeding results to ``collect`` as they finish."""
    from joblib import Parallel, delayed, parallel_config

    jobs = (delayed(fn)(*args) for fn, args in tasks)
    if info.backend == "loky":
        with parallel_config(backend="loky", n_jobs=info.n_jobs, inner_max_num_threads=1):
            _consume(Parallel(return_as="generator_unordered")(jobs), collect)
        return
    with _dask_client(info) as _client:
        with parallel_config(backend="dask", scatter=[payload]):
            _consume(Parallel(return_as="generator_unordered")(jobs), collect)


@contextmanager
def _workers_ignore_sigint():
    """Ignore SIGINT while a LocalCluster spawns its worker processes, which inherit the ignored
    disposition: Ctrl-C at a terminal (sent to the whole process group) then reaches only this
    process, which closes the cluster, instead of printing a KeyboardInterrupt traceback from
    every Dask worker. (A blocked signal mask is not inherited by Dask's spawned workers; an
    ignored disposition is.) The price: a Ctrl-C during the few seconds of the start is ignored."""
    if threading.current_thread() is not threading.main_thread():
        yield  # signal handlers can only be changed from the main thread
        return
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


class _dask_client:
    """A Dask client on ``info.scheduler_address``, or on a LocalCluster of ``info.n_jobs``
    single-threaded worker processes started (and closed) here, with generous timeouts so that a
    slow start on a loaded machine is waited for, and a clear error naming what timed out."""

    def __init__(self, info):
        self.info = info
        self.cluster = None
        self.client = None

    def __enter__(self):
        import dask
        from dask.distributed import Client, LocalCluster

        info = self.info
        if info.scheduler_address:
            try:
                self.client = Client(info.scheduler_address, timeout=DASK_CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as exc:
                raise BackendError(
                    f"run.scheduler_address = {info.scheduler_address!r}: no Dask scheduler answered within "
                    f"{DASK_CONNECT_TIMEOUT_S:g} s ({type(exc).__name__})"
                ) from None
            return self.client
        t = f"{DASK_START_TIMEOUT_S:g}s"
        try:
            with dask.config.set({"distributed.comm.timeouts.connect": t}), _workers_ignore_sigint():
                self.cluster = LocalCluster(
                    n_workers=info.n_jobs, threads_per_worker=1, processes=True, dashboard_address=None,
                    # no dashboard, and the scheduler's HTTP server on a free loopback port: with
                    # None it takes :8787 and warns when another cluster holds that port
                    scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                    # no worker chatter on the console: cancelled tasks on Ctrl-C, and the ERROR (with a
                    # traceback) a worker logs when the cluster closes while it sends data to another
                    # (a worker-to-worker "get data" cut by the teardown, seen 1 CI run in several);
                    # a failed task still reaches this process as its exception, a lost worker as
                    # KilledWorker
                    silence_logs=logging.CRITICAL,
                    death_timeout=DASK_START_TIMEOUT_S,
                    env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"})
                self.client = Client(self.cluster, timeout=DASK_START_TIMEOUT_S)
                self.client.wait_for_workers(info.n_jobs, timeout=DASK_START_TIMEOUT_S)
        except (OSError, TimeoutError, RuntimeError) as exc:
            self.__exit__(None, None, None)
            raise RuntimeError(
                f"Dask LocalCluster: {info.n_jobs} worker processes did not start and register with the "
                f"scheduler within {DASK_START_TIMEOUT_S:g} s (distributed.comm.timeouts.connect); the machine "
                f"may be overloaded ({type(exc).__name__}: {exc})"
            ) from exc
        return self.client

    def __exit__(self, exc_type, exc, tb):
        # leaving on an exception (Ctrl-C, a failed chunk) tears the cluster down with tasks in
        # flight: the closed-connection errors Dask and tornado then log are expected, not news
        with _quiet_loggers(("distributed", "tornado", "asyncio") if exc_type is not None else ()):
            if self.client is not None:
                self.client.close(timeout=30)
            if self.cluster is not None:
                self.cluster.close(timeout=30)
        return False


@contextmanager
def _quiet_loggers(names):
    """Silence the named loggers and all their children for the duration of the block."""
    prefixes = tuple(names)
    known = [n for n in logging.Logger.manager.loggerDict if n.startswith(prefixes)] if prefixes else []
    loggers = [logging.getLogger(n) for n in sorted(set(known) | set(prefixes))]
    old = [lg.disabled for lg in loggers]
    for lg in loggers:
        lg.disabled = True
    try:
        yield
    finally:
        for lg, d in zip(loggers, old):
            lg.disabled = d
