"""The streamed Sobol' design of a study (``[sampling.sobol] streamed = true``).

The in-memory path (:func:`impmob_uq.runner.run_design`, then
:func:`impmob_uq.study.summaries.sobol_tables`) holds the design and every sample's outputs. A
million-row Sobol' study (60 parameters, second order, N = 8192) does not fit that way, so here:

* the Saltelli design is a :class:`~impmob_uq.uq.sampling.SaltelliStream` (the base sequence
  only; each chunk's rows are made in its worker), one per randomized-QMC replicate;
* :func:`~impmob_uq.runner.streaming.run_stream` solves it a chunk at a time (``blocks_per_chunk``
  whole base blocks), writes every chunk to the study's chunk folder (``--resume`` reads them back
  in their place: the same bits) and hands it, in design order, to
  :class:`~impmob_uq.runner.sobol_sums.SaltelliSums`, which keeps the sums of every estimator the
  tables need (rms, band mean squares, second order of the unit accelerations, the prefixes of the
  convergence table) and nothing of size N;
* :func:`streamed_sobol_tables` writes the tables of :func:`~impmob_uq.study.summaries.sobol_tables`
  (same names, columns and row order; the numbers equal to 1e-12) from those sums.

Not written: the per-sample tables ``design_sobol`` and ``samples_rms_sobol`` (a note and the
manifest say so). The adaptive design (``target_width``) is refused with ``streamed``.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd

from ..runner import ChunkStore
from ..runner.sobol_sums import SaltelliSums
from ..runner.streaming import StreamRunResult, run_stream
from ..stats.sobol import (
    ConstantOutputWarning,
    SobolConvergence,
    sobol_indices_streamed_replicated,
)
from .summaries import (
    sobol_bands_table,
    sobol_convergence_table,
    sobol_interval_note,
    sobol_rms_table,
)

__all__ = ["StreamedDesign", "StreamedSobolRun", "NOT_WRITTEN", "make_streamed_design", "run_streamed_sobol",
           "streamed_sobol_tables", "streamed_preflight", "streamed_note", "convergence_sizes"]

#: the per-sample tables of the in-memory Sobol' path that a streamed design does not write
NOT_WRITTEN = ("design_sobol", "samples_rms_sobol")


@dataclass(frozen=True, eq=False)
class StreamedDesign:
    """A Saltelli design made chunk by chunk: what the manifest and the tables need of it.

    ``stream`` (:class:`~impmob_uq.uq.sampling.SaltelliStream`) writes any row range;
    ``settings`` are the ``[sampling.sobol]`` settings it was made from (sizes overridden, e.g.
    ``--n-sobol``); ``replicate`` is its randomized-QMC index."""

    stream: object
    settings: object
    replicate: int = 0
    method: str = "saltelli"
    streamed: bool = True

    @property
    def n_base(self) -> int:
        return int(self.stream.n_base)

    @property
    def n_samples(self) -> int:
        return int(self.stream.n_samples)

    @property
    def seed(self) -> int:
        return int(self.stream.seed)

    @property
    def calc_second_order(self) -> bool:
        return bool(self.stream.calc_second_order)

    @property
    def names(self) -> tuple:
        return tuple(self.stream.names)

    @property
    def blocks_per_chunk(self) -> int:
        return int(self.settings.blocks_per_chunk)

    @property
    def chunk_rows(self) -> int:
        return min(int(self.blocks_per_chunk), self.n_base) * int(self.stream.step)

    def fingerprint(self) -> str:
        """The stream's fingerprint (method, seed, size, names, base sequence, marginals)."""
        return self.stream.fingerprint()


@dataclass
class StreamedSobolRun:
    """One streamed replicate: its sums and what the run did (no per-sample outputs)."""

    channels: object
    band_channels: np.ndarray | None
    sums: SaltelliSums
    run: StreamRunResult

    @property
    def failures(self) -> list:
        return sorted(self.sums.failures)

    @property
    def seconds_compute(self) -> float:
        return float(self.run.seconds.get("chunks", 0.0))

    @property
    def n_chunks_computed(self) -> int:
        return int(self.run.n_chunks_computed)

    @property
    def n_chunks_read(self) -> int:
        return int(self.run.n_chunks_read)


def make_streamed_design(study, settings, replicate: int = 0) -> StreamedDesign:
    """The streamed Saltelli design of ``settings`` (``[sampling.sobol]``), replicate ``replicate``."""
    from ..uq.sampling import replicate_seed, saltelli_stream

    stream = saltelli_stream(study.space, settings.n, replicate_seed(settings.seed, replicate),
                             calc_second_order=bool(settings.options.get("calc_second_order")))
    return StreamedDesign(stream, settings, int(replicate))


def convergence_sizes(n_base: int, min_n_base: int = 16) -> tuple:
    """The base sizes of the convergence table (:func:`~impmob_uq.stats.sobol.sobol_convergence`'s
    default: N, N/2, ... while at least ``min_n_base``), or () when N < 32 (as the in-memory path)."""
    if n_base < 32:
        return ()
    sizes, n = [], int(n_base)
    while n >= min_n_base:
        sizes.append(n)
        if n % 2:
            break
        n //= 2
    return tuple(sorted(sizes))


def _accel_columns(channels) -> list:
    return [j for j, q in enumerate(channels.table["quantity"]) if q == "accel"]


def _band_shape(ctx):
    red = ctx.reduction
    if red.band_edges_hz is None:
        return None, None
    cols = ctx.channel_subset(red.band_quantities)
    return (len(red.band_edges_hz), len(cols)), cols


def _sums(study, settings, ctx, replicate: int) -> SaltelliSums:
    second = bool(settings.options.get("calc_second_order"))
    acc = _accel_columns(ctx.channels)
    shape, _ = _band_shape(ctx)
    # replicate 0 keeps the bootstrap sums (its intervals, the second order's, and the fallback
    # when a replicate fails); the other replicates give only their point estimates
    return SaltelliSums(study.space.to_salib_problem(), settings.n, calc_second_order=second,
                        n_channels=len(ctx.channels.names), second_order_columns=acc if replicate == 0 else (),
                        band_shape=shape, convergence_columns=acc, convergence_sizes=convergence_sizes(settings.n),
                        bootstrap=replicate == 0)


def streamed_preflight(study, settings, ctx, execution, chunk_dir):
    """Memory (a chunk per worker, the buffered chunks and the sums) and disk (the chunk store of
    every replicate) of the streamed design, checked against what is available; returns the
    memory estimate (for the study's total)."""
    from ..runner import check_resources, estimate_run
    from ..runner.preflight import ResourceEstimate

    second = bool(settings.options.get("calc_second_order"))
    step = (2 if second else 1) * study.space.n_groups + 2
    rows = settings.n * step
    chunk_rows = min(rows, int(settings.blocks_per_chunk) * step)
    # chunks in flight and buffered: one per worker plus as many waiting for their turn
    chunk = estimate_run(ctx, chunk_rows * 2 * max(1, execution.n_jobs), chunk_size=study.run.chunk_size,
                         n_jobs=execution.n_jobs, include_design=False, include_summaries=False, store=False,
                         label="sampling.sobol (streamed)")
    shape, _ = _band_shape(ctx)
    n_acc = len(_accel_columns(ctx.channels))

    def sums_bytes(replicate):
        return SaltelliSums.estimate_bytes(
            study.space.n_groups, settings.n, calc_second_order=second, n_channels=len(ctx.channels.names),
            n_second_order=n_acc if replicate == 0 else 0, n_band_values=0 if shape is None else int(np.prod(shape)),
            n_convergence=n_acc, convergence_sizes=convergence_sizes(settings.n), bootstrap=replicate == 0)

    sums = sums_bytes(0) + (settings.replicates - 1) * sums_bytes(1)
    memory = ResourceEstimate(
        n_rows=rows * settings.replicates, memory_bytes=int(chunk.memory_bytes + sums), disk_bytes=0,
        memory_per_row_bytes=0.0, disk_per_row_bytes=0.0, memory_fixed_bytes=int(chunk.memory_bytes + sums),
        memory_parts={**chunk.memory_parts, "Sobol' sums": sums}, label="sampling.sobol (streamed)")
    hints = ("lower sampling.sobol.blocks_per_chunk or [run] chunk_size",)
    check_resources(memory, hints=hints)
    if chunk_dir is not None:
        disk = estimate_run(ctx, rows * settings.replicates, chunk_size=study.run.chunk_size, n_jobs=execution.n_jobs,
                            include_design=False, include_summaries=False, store=True,
                            label="sampling.sobol (streamed)")
        check_resources(disk, available_memory=2**62, results_root=Path(chunk_dir).parent,
                        hints=("lower sampling.sobol.n_base (or --n-sobol), or free disk for the chunk store",))
    return memory


def run_streamed_sobol(study, settings, ctx, execution, chunk_dir, resume, fail_fast, say) -> list:
    """Every replicate of the streamed Sobol' design through the streamed runner.

    Returns a list of ``(StreamedDesign, StreamedSobolRun)``, replicate 0 (the study's design)
    first, as the in-memory path's replicas."""
    replicas = []
    _, band_cols = _band_shape(ctx)
    for r in range(settings.replicates):
        design = make_streamed_design(study, settings, r)
        sums = _sums(study, settings, ctx, r)
        key = "sobol" if r == 0 else f"sobol_r{r}"
        store = None if chunk_dir is None else ChunkStore(Path(chunk_dir) / key)
        what = "the study's design" if r == 0 else f"replicate {r} of {settings.replicates - 1} (randomized QMC)"
        say(f"sobol (streamed, {what}): {design.n_samples} model runs in chunks of {design.chunk_rows} rows")
        run = run_stream(ctx, design.stream, consume=sums, outputs=None, chunk_size=design.chunk_rows,
                         batch_size=study.run.chunk_size, n_jobs=execution.n_jobs, backend=execution.backend,
                         scheduler_address=execution.scheduler_address, store=store, resume=resume,
                         progress=not say.quiet, fail_fast=fail_fast,
                         fingerprint_extra=study.sha256 + " sobol streamed")
        if run.n_chunks_read:
            say(f"sobol (streamed): {run.n_chunks_read} of {run.n_chunks} chunks read back from {store.folder}")
        replicas.append((design, StreamedSobolRun(ctx.channels, band_cols, sums, run)))
    return replicas


def streamed_note(design, replicates: int) -> str:
    """What the streamed design did and which per-sample tables it leaves out (a study note)."""
    reps = f" x {replicates} randomized-QMC replicates" if replicates > 1 else ""
    return (f"Sobol' design streamed ([sampling.sobol] streamed = true): N = {design.n_base}, "
            f"{design.n_samples:,} model runs{reps}, made and solved chunk by chunk "
            f"({design.blocks_per_chunk} base blocks = {design.chunk_rows:,} rows per chunk), the indices from "
            "sums accumulated chunk by chunk; the per-sample tables "
            + " and ".join(f"{t}.csv" for t in NOT_WRITTEN) + " are not written.")


def _indices(accs, use_reps):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConstantOutputWarning)
        if use_reps:
            return sobol_indices_streamed_replicated(accs)
        return accs[0].result()


def _columns(res, cols):
    pick = {k: getattr(res, k)[:, cols] for k in ("S1", "S1_conf", "ST", "ST_conf")}
    return replace(res, **pick, S2=None, S2_conf=None)


def streamed_sobol_tables(study, design, r, band_centers, replicates=()) -> tuple[dict, str]:
    """:func:`~impmob_uq.study.summaries.sobol_tables` of a streamed design, from its sums.

    Same tables (``sobol_rms``, ``sobol_bands``, ``sobol_second_order``, ``sobol_convergence``),
    columns and row order; randomized-QMC intervals from the ``replicates`` when there are two or
    more of them and no failed run, else the bootstrap of replicate 0. With failed model runs:
    the in-memory path's note table, and ``failures`` (design, sample, message, the parameter
    values of the failed rows)."""
    if r.failures:
        n_fail = len(r.failures)
        note = pd.DataFrame({"note": [(f"Sobol' indices not computed: {n_fail} failed model runs "
                                       "(see failures.csv)")]})
        rows = []
        for i, msg in r.failures:
            row = {"design": "sobol", "sample": i, "message": msg}
            row.update(dict(zip(design.names, design.stream.values(i, i + 1)[0])))
            rows.append(row)
        return ({"sobol_rms": note, "failures": pd.DataFrame(rows)},
                f"Sobol' indices not computed: {n_fail} failed model runs.")
    tables = {}
    names = list(r.channels.table["channel"])
    replicates = list(replicates)
    failed = sum(len(x.failures) for x in replicates)
    use_reps = len(replicates) >= 2 and not failed
    res = _indices([r.sums.rms] + [x.sums.rms for x in replicates], use_reps)
    note = sobol_interval_note(res, len(replicates), failed)
    tables["sobol_rms"] = sobol_rms_table(res, names)
    if r.sums.bands is not None:
        rb = _indices([r.sums.bands] + [x.sums.bands for x in replicates], use_reps)
        tables["sobol_bands"] = sobol_bands_table(rb, [names[i] for i in r.band_channels], band_centers)
    acc = list(r.sums.second_order_columns) if r.sums.second_order is not None else _accel_columns(r.channels)
    if r.sums.second_order is not None:  # SALib's estimator and bootstrap, per unit acceleration rms
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConstantOutputWarning)
            r2 = r.sums.second_order.result()
        k = len(r2.names)
        parts = []
        for jj, j in enumerate(acc):
            s2, s2c = r2.S2[:, :, jj], r2.S2_conf[:, :, jj]
            pairs = [(i, m) for m in range(k) for i in range(m) if np.isfinite(s2[i, m]) and np.isfinite(s2c[i, m])]
            parts.append(pd.DataFrame({
                "channel": names[j], "parameter": [r2.names[i] for i, _ in pairs],
                "with": [r2.names[m] for _, m in pairs], "S2": [s2[i, m] for i, m in pairs],
                "S2_conf": [s2c[i, m] for i, m in pairs]}))
        if parts:
            tables["sobol_second_order"] = pd.concat(parts, ignore_index=True)
    sizes = convergence_sizes(design.n_base)
    if sizes:
        cols = list(r.sums.convergence_columns)
        results = tuple(
            _columns(res, cols) if n == design.n_base
            else _indices([r.sums.prefix[n]] + [x.sums.prefix[n] for x in replicates], use_reps)
            for n in sizes)
        conv = SobolConvergence(sizes, results)
        tables["sobol_convergence"] = sobol_convergence_table(conv, [names[j] for j in cols])
    return tables, note
