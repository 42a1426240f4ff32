"""Streamed runs: designs made per chunk, outputs consumed per chunk, memory bounded by a chunk.

:func:`run_design` holds the whole design and every sample's outputs, which is right for the
study's Monte Carlo and Sobol' runs (their tables keep every sample) but not for a million-row
Sobol' study (the 60-parameter design alone is 480 MB, twice with its unit points). Here:

* the design is a *source* that writes any row range on request (:class:`ArraySource` for an
  array in memory, :class:`~impmob_uq.uq.sampling.SaltelliStream` for a Saltelli design, whose
  task for a chunk carries only the chunk's base rows); each worker makes its rows itself;
* a worker solves its chunk in batches of ``batch_size`` rows (the per-sample PSDs of a batch are
  the only large array) and keeps the rms of the ``outputs`` channels only;
* every finished chunk goes to the :class:`~impmob_uq.runner.store.ChunkStore` (atomically) and
  then to ``consume`` in chunk order (chunks finishing early wait in a small buffer), so that a
  consumer that accumulates sums (:class:`~impmob_uq.stats.sobol.SaltelliAccumulator`) gives the
  same bits for every backend, ``n_jobs`` and resume: on resume the stored chunks are read back
  in their place in the order.

:func:`run_sobol_streamed` is the Sobol' study on top: a Saltelli stream, chunks of whole base
blocks, the accumulator fed chunk by chunk.
"""

from __future__ import annotations

import pickle
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from ..errors import ImpmobError, InputError
from ..progress import Progress
from ..solver import check_frequency_grid
from .executor import DASK_CONNECT_TIMEOUT_S, _run_tasks, _solve_rows, evaluate_chunk, quiet_worker_sigint
from .preflight import check_backend
from .reduction import FunctionContext, reduce_psd
from .store import ChunkResult, ChunkStore
from .store import fingerprint as _fingerprint

__all__ = ["ArraySource", "StreamRunResult", "evaluate_rows", "run_stream", "run_sobol_streamed"]


@dataclass(frozen=True, eq=False)
class _ArrayRows:
    rows: np.ndarray

    def values(self) -> np.ndarray:
        return self.rows


@dataclass(frozen=True, eq=False)
class ArraySource:
    """A design already in memory as a row source (``values (n_samples, n_params)``)."""

    array: np.ndarray

    @property
    def n_samples(self) -> int:
        return int(np.asarray(self.array).shape[0])

    def rows(self, start: int, stop: int) -> _ArrayRows:
        return _ArrayRows(np.asarray(self.array, dtype=float)[start:stop])

    def values(self, start: int, stop: int) -> np.ndarray:
        return self.rows(start, stop).values()

    def fingerprint(self) -> str:
        return _fingerprint(np.asarray(self.array, dtype=float))


@dataclass
class StreamRunResult:
    """What a streamed run did (the outputs went to ``consume`` and the store)."""

    n_samples: int
    chunk_size: int
    n_chunks: int
    n_chunks_computed: int
    n_chunks_read: int
    complete: bool
    failures: list
    seconds_wall: float
    #: summed over the workers [s]: making the rows, the solves, the reductions to rms
    seconds: dict = field(default_factory=dict)
    #: in the parent [s]: the consumer (e.g. the Sobol' sums) and the store writes and reads
    seconds_parent: dict = field(default_factory=dict)
    backend: str = "sequential"
    n_jobs: int = 1


def evaluate_rows(ctx, task, index: int, start: int, outputs, batch_size: int, fail_fast: bool = False) -> ChunkResult:
    """Make the rows of ``task`` (a source's ``rows(start, stop)``), solve them in batches of
    ``batch_size`` and keep the rms of the ``outputs`` columns (runs inside a worker), and the
    band mean squares when the context's reduction has bands (``ChunkResult.band_ms``).

    ``ChunkResult.seconds`` is the whole chunk; ``ChunkResult.timings`` (an attribute set here)
    splits it into ``design``, ``solve`` and ``reduce``."""
    t0 = time.perf_counter()
    values = np.asarray(task.values(), dtype=float)
    t_design = time.perf_counter() - t0
    n = values.shape[0]
    t_solve = t_reduce = 0.0
    out = bands = None
    failures = []
    keep_bands = not isinstance(ctx, FunctionContext) and ctx.reduction.band_edges_hz is not None
    for a in range(0, n, int(batch_size)):
        v = values[a:a + int(batch_size)]
        t1 = time.perf_counter()
        rms = band = None
        if not isinstance(ctx, FunctionContext):
            try:
                psd, ms = _solve_rows(ctx, v)
                t2 = time.perf_counter()
                rms, band, _ = reduce_psd(ctx, psd, ms)
                t_solve += t2 - t1
                t_reduce += time.perf_counter() - t2
            except ImpmobError:
                if fail_fast:
                    raise
        if rms is None:  # a plain function, or a batch with a failed sample: isolate it
            res = evaluate_chunk(ctx, index, start + a, v, fail_fast)
            rms, band = res.rms, res.band_ms
            failures += res.failures
            t_solve += time.perf_counter() - t1
        rms = rms if outputs is None else rms[:, outputs]
        if out is None:
            out = np.empty((n, rms.shape[1]))
            if keep_bands:
                bands = np.empty((n,) + band.shape[1:], dtype=band.dtype)
        out[a:a + v.shape[0]] = rms
        if keep_bands:
            bands[a:a + v.shape[0]] = band
    if out is None:
        out = np.empty((0, 0 if outputs is None else len(outputs)))
    res = ChunkResult(index, start, out, bands, None, failures, time.perf_counter() - t0)
    res.timings = {"design": t_design, "solve": t_solve, "reduce": t_reduce}
    return res


_STREAM_CACHE: dict = {}


def _stream_worker(payload: bytes, key: str, index: int, start: int, task, fail_fast: bool) -> ChunkResult:
    """Worker entry point: the context (and the outputs, batch size) unpickled once per process."""
    quiet_worker_sigint()
    prepared = _STREAM_CACHE.get(key)
    if prepared is None:
        _STREAM_CACHE.clear()
        prepared = _STREAM_CACHE[key] = pickle.loads(payload)
    ctx, outputs, batch_size = prepared
    return evaluate_rows(ctx, task, index, start, outputs, batch_size, fail_fast)


def run_stream(
    ctx,
    source,
    *,
    consume=None,
    outputs=None,
    chunk_size: int = 2048,
    batch_size: int = 64,
    n_jobs: int = 1,
    backend: str = "loky",
    scheduler_address: str | None = None,
    store: ChunkStore | None = None,
    resume: bool = False,
    progress: bool = True,
    fail_fast: bool = False,
    fingerprint_extra: str = "",
    max_chunks: int | None = None,
) -> StreamRunResult:
    """Run every row of ``source`` through the coupled solver, a chunk at a time, and hand each
    chunk's rms outputs to ``consume(ChunkResult)`` in chunk order; nothing of size N is kept.

    Parameters
    ----------
    ctx : RunContext or FunctionContext
        Its reduction should keep no PSDs and no bands (only the rms is kept here).
    source : ArraySource, SaltelliStream or any object with ``n_samples``, ``rows(start, stop)``
        (a picklable task with ``values()``) and ``fingerprint()``
    consume : callable, optional
        Called with every chunk (``rms (rows, n_outputs)``, ``start``, ``failures``) in order.
    outputs : sequence of int, optional
        Channel columns kept (default all).
    chunk_size : rows per chunk (one task, one stored file); ``batch_size`` rows per solve.
    n_jobs, backend, scheduler_address, fail_fast : as :func:`~impmob_uq.runner.run_design`
    store, resume : the durable chunks; with ``resume`` the finished chunks are read back in
        their place in the order instead of being computed
    max_chunks : int, optional
        Compute at most this many new chunks, then return (``complete = False``): an interrupted
        run, for tests and for splitting a long run into sessions.

    Raises
    ------
    InputError
        Bad sizes or outputs; a store written for another study, design or chunking.
    """
    n = int(source.n_samples)
    chunk_size, batch_size = int(chunk_size), int(batch_size)
    if chunk_size < 1 or batch_size < 1:
        raise InputError(f"chunk_size = {chunk_size!r}, batch_size = {batch_size!r}: expected integers >= 1")
    if max_chunks is not None and int(max_chunks) < 0:
        raise InputError(f"max_chunks = {max_chunks!r}: expected None or an integer >= 0")
    if outputs is not None:
        outputs = np.asarray(outputs, dtype=int)
        n_ch = len(ctx.channels.names)
        if outputs.ndim != 1 or outputs.size == 0 or outputs.min() < 0 or outputs.max() >= n_ch:
            raise InputError(f"outputs = {outputs.tolist()!r}: expected channel indices in 0..{n_ch - 1}")
    info = check_backend(backend, n_jobs, scheduler_address, timeout_s=DASK_CONNECT_TIMEOUT_S)
    check_frequency_grid(ctx.f_hz)
    t_wall = time.perf_counter()
    chunks = [(i, s, min(s + chunk_size, n)) for i, s in enumerate(range(0, n, chunk_size))]
    key = _fingerprint(ctx.fingerprint(), source.fingerprint(), None if outputs is None else outputs.tolist(),
                       fingerprint_extra, "stream")
    done: set[int] = set()
    if store is not None:
        done = store.prepare(key, n, chunk_size, resume)
    todo = [c for c in chunks if c[0] not in done]
    if max_chunks is not None:
        todo = todo[:int(max_chunks)]
    bar = Progress(n, label="samples", enabled=progress)
    seconds = {"design": 0.0, "solve": 0.0, "reduce": 0.0, "chunks": 0.0}
    parent = {"consume": 0.0, "store": 0.0}
    failures: list = []
    pending: dict = {}
    state = {"next": 0, "read": 0}

    def feed(res: ChunkResult) -> None:
        failures.extend(res.failures)
        if consume is not None:
            t = time.perf_counter()
            consume(res)
            parent["consume"] += time.perf_counter() - t

    def drain() -> None:
        """Feed every chunk that is next in the order: computed (buffered) or stored."""
        while state["next"] < len(chunks):
            i = state["next"]
            if i in pending:
                feed(pending.pop(i))
            elif i in done:
                t = time.perf_counter()
                res = store.read(i)
                parent["store"] += time.perf_counter() - t
                state["read"] += 1
                bar.update(res.rms.shape[0])
                feed(res)
            else:
                return
            state["next"] += 1

    def collect(res: ChunkResult) -> None:
        if store is not None:
            t = time.perf_counter()
            store.write(res)
            parent["store"] += time.perf_counter() - t
        for k, v in getattr(res, "timings", {}).items():
            seconds[k] += v
        seconds["chunks"] += res.seconds
        bar.update(res.rms.shape[0])
        pending[res.index] = res
        drain()

    drain()
    if info.backend == "sequential" or not todo:
        prepared = (ctx, outputs, batch_size)
        for i, a, b in todo:
            collect(evaluate_rows(prepared[0], source.rows(a, b), i, a, outputs, batch_size, fail_fast))
    else:
        payload = pickle.dumps((ctx, outputs, batch_size), protocol=4)
        tasks = ((_stream_worker, (payload, key, i, a, source.rows(a, b), fail_fast)) for i, a, b in todo)
        _run_tasks(tasks, payload, info, collect)
    drain()
    complete = state["next"] == len(chunks)
    failures = sorted(failures)
    if failures and progress:
        sys.stderr.write(f"warning: {len(failures)} of {n} samples failed\n")
    return StreamRunResult(n, chunk_size, len(chunks), len(todo), state["read"], complete, failures,
                           time.perf_counter() - t_wall, seconds, parent, info.backend, int(info.n_jobs))


def run_sobol_streamed(
    ctx,
    stream,
    *,
    outputs=None,
    blocks_per_chunk: int = 16,
    conf_level: float = 0.95,
    num_resamples: int = 100,
    seed: int | None = None,
    bootstrap: bool = True,
    **run_options,
):
    """Sobol' indices of a Saltelli stream (S1, ST and, with second order, S2), the design made
    and the sums accumulated chunk by chunk (:class:`~impmob_uq.stats.sobol.SaltelliAccumulator`).

    Parameters
    ----------
    ctx : RunContext or FunctionContext
    stream : :class:`~impmob_uq.uq.sampling.SaltelliStream`
    outputs : channel columns analysed (default all); the result's output axis follows them
    blocks_per_chunk : whole Saltelli blocks (``step`` rows each) per chunk
    conf_level, num_resamples, seed, bootstrap : as the accumulator (``seed`` None: its default)
    **run_options : :func:`run_stream` options (``batch_size``, ``n_jobs``, ``backend``,
        ``store``, ``resume``, ``max_chunks`` ...)

    Returns
    -------
    (SobolResult or None, StreamRunResult)
        None when the run stopped early (``max_chunks``); indices of shape ``(k, n_outputs)``.
    """
    from ..stats.sobol import DEFAULT_SEED, SaltelliAccumulator

    if isinstance(blocks_per_chunk, bool) or int(blocks_per_chunk) != blocks_per_chunk or blocks_per_chunk < 1:
        raise InputError(f"blocks_per_chunk = {blocks_per_chunk!r}: expected an integer >= 1")
    problem = stream.space.to_salib_problem()
    n_out = len(ctx.channels.names) if outputs is None else len(outputs)
    acc = SaltelliAccumulator(problem, stream.n_base, n_out, calc_second_order=stream.calc_second_order,
                              conf_level=conf_level, num_resamples=num_resamples,
                              seed=DEFAULT_SEED if seed is None else seed, bootstrap=bootstrap)
    run = run_stream(ctx, stream, consume=lambda res: acc.add(res.rms), outputs=outputs,
                     chunk_size=int(blocks_per_chunk) * stream.step, **run_options)
    if not run.complete:
        return None, run
    t = time.perf_counter()
    result = acc.result()
    run.seconds_parent["estimate"] = time.perf_counter() - t
    return result, run

