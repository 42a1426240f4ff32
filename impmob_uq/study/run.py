"""The study runner: where the stages meet, top to bottom.

study -> sample designs -> nominal coupled response -> coupled solve per chunk (reduced in the
workers) -> summaries (percentile envelopes, rms statistics, limits, Sobol, Morris) -> test levels
-> :class:`~impmob_uq.study.result.StudyResult`.

Nothing here writes a results folder: :func:`impmob_uq.io.results.write_results` does, from the
result. Chunks of the sample runs go to ``chunk_dir`` when one is given, so that ``resume=True``
continues an interrupted run.
"""

from __future__ import annotations

import os
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__
from ..physics.spectral import octave_bands
from ..runner import ChunkStore, Reduction, RunContext, run_design
from ..solver import solve
from . import sobol_streamed, summaries
from .config import Study
from .levels_stage import compute_levels
from .load_cases import run_load_cases
from .result import StudyResult

BAND_FRACTIONS = {"third_octave": 3, "sixth_octave": 6, "octave": 1}
#: channels whose per-sample PSDs the Monte Carlo run keeps (envelopes, levels) and whose band
#: mean squares the Sobol' run keeps; the reference point of a unit on feet is one of them
PSD_QUANTITIES = ("accel", "force", "modal", "free_accel", "ref_accel", "ref_force")
BAND_QUANTITIES = ("accel", "force", "ref_accel", "ref_force")


def run_study(
    study,
    *,
    n_monte_carlo: int | None = None,
    n_sobol: int | None = None,
    n_morris: int | None = None,
    n_jobs: int | None = None,
    backend: str | None = None,
    scheduler_address: str | None = None,
    resume: bool = False,
    chunk_dir=None,
    quiet: bool = False,
    fail_fast: bool = False,
):
    """Run every stage of ``study`` and return its result (nothing is written but chunks).

    Parameters
    ----------
    study : Study or another kind's study object (from :func:`impmob_uq.load_study`)
    n_monte_carlo, n_sobol, n_morris : int, optional
        Override the sample sizes of the study file (Sobol: the base sample N, a power of two).
    n_jobs, backend, scheduler_address : optional
        Parallel workers, ``"loky"`` or ``"dask"``, Dask scheduler address (``tcp://host:8786``).
        They never change the numbers.
    resume : bool
        Continue from the finished chunks in ``chunk_dir``.
    chunk_dir : path-like, optional
        Folder for durable chunks (``results/.<name>.chunks`` from the CLI); none by default.

    Returns
    -------
    StudyResult (for ``kind = "uq"``), or the result object of the study's own kind.
    """
    if not isinstance(study, Study):
        return _run_other_kind(study, quiet=quiet)
    if study.load_cases:  # one run per base-input axis (study/load_cases.py)
        return run_load_cases(study, run_study, chunk_dir=chunk_dir, quiet=quiet, n_monte_carlo=n_monte_carlo,
                              n_sobol=n_sobol, n_morris=n_morris, n_jobs=n_jobs, backend=backend,
                              scheduler_address=scheduler_address, resume=resume, fail_fast=fail_fast)
    t0 = time.perf_counter()
    say = _Say(quiet)
    execution = _execution(study.run, n_jobs, backend, scheduler_address)
    settings = _design_settings(study, {"monte_carlo": n_monte_carlo, "sobol": n_sobol, "morris": n_morris})
    _preflight(study, settings, execution, chunk_dir)
    designs = {key: _make_design(study, d) for key, d in settings.items()}
    with say.phase("nominal coupled response"):
        nominal = solve(study.system, study.f_hz, include_free=True, include_modal=True,
                        keep_paths=_has_acoustic_source(study))
    runs, designs, timings, adaptive, replicas = _run_designs(study, designs, execution, chunk_dir, resume,
                                                              fail_fast, say)
    # the summaries do not depend on the levels: they run here while the workers derive the
    # units' envelopes (the same tables either way)
    with say.phase("summaries and levels (percentiles, statistics, Sobol, Morris; envelopes, margins, "
                   "force limits)"):
        levels, (tables, notes) = compute_levels(
            study, runs.get("monte_carlo"), nominal, n_jobs=execution.n_jobs,
            alongside=lambda: _summaries(study, designs, runs, nominal, adaptive, replicas))
    tables.update(levels.tables)
    summary = summaries.summary_table(study, {**tables, "levels_summary": levels.summary}, nominal)
    tables["summary"] = summary
    if _streamed(designs.get("sobol")):
        notes.append(sobol_streamed.streamed_note(designs["sobol"], len(replicas)))
    notes = tuple(study.notes) + tuple(notes)
    timings["total"] = time.perf_counter() - t0
    return StudyResult(
        study=study, nominal=nominal, designs=designs, runs=runs, tables=tables, specs=levels.specs,
        summary=summary, notes=notes, messages=levels.messages,
        manifest=_manifest(study, designs, runs, notes, replicas),
        run_info=_run_info(execution, runs, timings),
    )


# ----------------------------------------------------------------------------- stages
class _Say:
    """Progress lines on stderr (nothing when quiet): one per phase, with its duration."""

    def __init__(self, quiet: bool) -> None:
        self.quiet = quiet

    def __call__(self, text: str) -> None:
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    def phase(self, label: str):
        from ..progress import phase

        return phase(label, enabled=not self.quiet)


def _execution(run, n_jobs, backend, scheduler_address):
    """Resolve and check the parallel backend before any work (unknown backend, missing Dask,
    unreachable scheduler, a scheduler without the Dask backend)."""
    from ..runner import check_backend

    return check_backend(run.backend if backend is None else backend, run.n_jobs if n_jobs is None else n_jobs,
                         scheduler_address or run.scheduler_address)


def _design_settings(study, overrides) -> dict:
    """The study's design settings, sizes overridden on request (``--n-mc`` ...)."""
    return {key: replace(d, n=int(overrides[key])) if overrides.get(key) else d for key, d in study.designs.items()}


def _make_design(study, settings):
    """The sample design of ``settings``: in memory, or streamed (a Sobol' design made chunk by chunk)."""
    if settings.streamed:
        return sobol_streamed.make_streamed_design(study, settings)
    return settings.make(study.space)


def _streamed(design) -> bool:
    return bool(getattr(design, "streamed", False))


def _reduction(study, key):
    """What the workers keep: PSDs (envelopes, levels) and the bare-carrier channels (blanket
    practice) for Monte Carlo only, band mean squares for Sobol."""
    return Reduction(keep_psd=(key == "monte_carlo"), band_edges_hz=_bands(study)[0] if key == "sobol" else None,
                     include_free=(key == "monte_carlo"), psd_quantities=PSD_QUANTITIES,
                     band_quantities=BAND_QUANTITIES, quadrature=study.frequency.quadrature,
                     refine_points=study.frequency.refine_points)


def _preflight(study, settings, execution, chunk_dir) -> None:
    """Refuse a run whose designs, reduced outputs or chunks would not fit in memory or on disk,
    with the numbers, before any design is drawn (issue 10, defect 5)."""
    from ..runner import check_resources, estimate_run

    total = None
    for key, d in settings.items():
        rows = d.expected_rows(study.space)
        if key == "sobol" and d.adaptive:  # the adaptive design may grow to max_n_base
            rows = replace(d, n=d.adaptive["max_n_base"]).expected_rows(study.space)
        rows *= d.replicates if key == "sobol" else 1  # replicates are all kept until the summaries
        ctx = RunContext(study.system, study.bindings(), study.f_hz, _reduction(study, key))
        if d.streamed:  # memory bounded by the chunks and the sums, disk by the chunk store
            est = sobol_streamed.streamed_preflight(study, d, ctx, execution, chunk_dir)
        else:
            est = estimate_run(ctx, rows, chunk_size=study.run.chunk_size, n_jobs=execution.n_jobs,
                               store=chunk_dir is not None, label=f"sampling.{key}")
            check_resources(est, results_root=None if chunk_dir is None else Path(chunk_dir).parent,
                            hints=(f"lower sampling.{key}.n (or the --n-* override)",))
        total = est if total is None else total + est
    if total is not None and len(settings) > 1:  # every design's results are held until the summaries
        check_resources(total, results_root=None if chunk_dir is None else Path(chunk_dir).parent,
                        hints=("lower the sample sizes of [sampling]",))


def _run_designs(study, designs, execution, chunk_dir, resume, fail_fast, say):
    runs, timings, adaptive, replicas = {}, {}, None, ()
    designs = dict(designs)
    for key, design in designs.items():
        ctx = RunContext(study.system, study.bindings(), study.f_hz, _reduction(study, key))
        say(f"{key}: {design.method}, {design.n_samples} model runs")
        t1 = time.perf_counter()
        if _streamed(design):  # made, solved and summed chunk by chunk (study/sobol_streamed.py)
            replicas = sobol_streamed.run_streamed_sobol(study, design.settings, ctx, execution, chunk_dir,
                                                         resume, fail_fast, say)
            designs[key], runs[key] = replicas[0]
            timings[key] = time.perf_counter() - t1
            continue
        runs[key] = _run(study, ctx, design, execution, fail_fast, say, chunk_dir, key, resume)
        if key == "sobol":
            replicas, adaptive = _run_sobol(study, study.designs["sobol"], design, runs[key], ctx, execution,
                                            fail_fast, say, chunk_dir, resume)
            designs[key], runs[key] = replicas[0]
        timings[key] = time.perf_counter() - t1
    return runs, designs, timings, adaptive, replicas


def _run(study, ctx, design, execution, fail_fast, say, chunk_dir=None, key=None, resume=False, values=None):
    """One design (or the new rows ``values`` of a grown design) through the runner."""
    store = None if chunk_dir is None or key is None else ChunkStore(Path(chunk_dir) / key)
    return run_design(
        ctx, design.values if values is None else values, chunk_size=study.run.chunk_size,
        n_jobs=execution.n_jobs, backend=execution.backend, scheduler_address=execution.scheduler_address,
        store=store, resume=resume, progress=not say.quiet, fail_fast=fail_fast,
        fingerprint_extra=study.sha256 + design.fingerprint() if values is None else "",
    )


def _summaries(study, designs, runs, nominal, adaptive, replicas=()):
    """Every summary table, keyed by its results file, and the statistics notes."""
    tables = summaries.nominal_tables(study, nominal)
    held = [k for k, d in designs.items() if not _streamed(d)]  # a streamed design has no per-sample tables
    sample_tables, design_frames = summaries.design_tables(study, {k: designs[k] for k in held},
                                                           {k: runs[k] for k in held})
    tables.update(design_frames)
    tables.update(sample_tables)
    tables["provenance"] = summaries.provenance_table(study)
    heritage = summaries.heritage_table(study)
    if heritage is not None:
        tables["heritage_fits"] = heritage
    notes = []
    if "monte_carlo" in runs:
        mc, extras = summaries.monte_carlo_tables(study, runs["monte_carlo"], nominal)
        tables.update(mc)
        notes += extras["notes"]
    if "sobol" in runs:
        tables_of = sobol_streamed.streamed_sobol_tables if _streamed(designs["sobol"]) else summaries.sobol_tables
        sob, note = tables_of(study, designs["sobol"], runs["sobol"], _bands(study)[1],
                              replicates=[r for _, r in replicas[1:]])
        if "failures" in sob and "failures" in tables:
            sob["failures"] = pd.concat([tables["failures"], sob["failures"]], ignore_index=True)
        tables.update(sob)
        notes.append(note)
        if adaptive is not None:
            tables["sobol_adaptive"] = adaptive
    if "morris" in runs:
        morris = summaries.morris_table(study, designs["morris"], runs["morris"])
        if morris is not None:
            tables["morris"] = morris
    return tables, notes


def _bands(study):
    if study.outputs.bands == "none":
        return None, None
    ob = octave_bands(study.frequency.min_hz, study.frequency.max_hz, BAND_FRACTIONS[study.outputs.bands])
    return tuple(map(tuple, ob.edges_hz)), np.asarray(ob.nominal_hz, dtype=float)


def _has_acoustic_source(study) -> bool:
    """An acoustic source among the loads: the nominal response keeps each load path's PSD."""
    return any(src.kind == "acoustic" for src in study.system.excitation.sources)


def _run_other_kind(study, *, quiet: bool):
    """Studies of the other kinds compute their own result objects: the Section II two-DOF
    study and the CalculiX validation of the MetOp-like panel."""
    if study.kind == "two_dof":
        from .two_dof import compute_two_dof

        return compute_two_dof(study)
    from .metop_fe import compute_fe_validation

    return compute_fe_validation(study, quiet=quiet)


def _widest_top_intervals(study, replicas, top):
    """Widest full ST interval (2 ST_conf) among the ``top`` ranked parameters of each unit's
    acceleration rms channel: randomized-QMC replicate intervals when there are three or more
    replicates without failures, else the bootstrap."""
    from ..stats.sobol import sobol_indices_replicated, sobol_indices_vectorized, widest_top_interval

    r = replicas[0][1]
    names = r.channels.names
    cols = [r.channels.index(u.name, "accel", u.interface_dofs[0]) for u in study.system.units]
    problem = study.space.to_salib_problem()
    second = bool(study.designs["sobol"].options.get("calc_second_order"))
    if len(replicas) >= 3 and not any(rr.failures for _, rr in replicas):
        res = sobol_indices_replicated([rr.rms[:, cols] for _, rr in replicas], problem, calc_second_order=second)
    else:
        res = sobol_indices_vectorized(r.rms[:, cols], problem, calc_second_order=second)
    return {names[c]: widest_top_interval(res, top, (j,)) for j, c in enumerate(cols)}


def _run_sobol(study, settings, design, run0, ctx, execution, fail_fast, say, chunk_dir, resume):
    """The Sobol' design and its independently scrambled replicates (``settings.replicates`` of
    them, replicate 0 the study's design), grown by :func:`_adapt_sobol` when the study asks.

    Returns ``(replicas, adaptive)``: a list of ``(design, run)``, and the adaptive history table
    (or None)."""
    from ..uq.sampling import make_replicated_designs

    replicas = [(design, run0)]
    if settings.replicates > 1:
        extra = make_replicated_designs(study.space, settings.method, design.n_base, settings.seed,
                                        settings.replicates, **settings.options)[1:]
        say(f"sobol: {len(extra)} more independently scrambled replicates of {design.n_samples} model runs "
            "(randomized-QMC intervals)")
        for i, d in enumerate(extra, 1):
            replicas.append((d, _run(study, ctx, d, execution, fail_fast, say, chunk_dir, f"sobol_r{i}", resume)))
    if not settings.adaptive:
        return replicas, None
    return _adapt_sobol(study, settings, replicas, ctx, execution, fail_fast, say)


def _adapt_sobol(study, settings, replicas, ctx, execution, fail_fast, say):
    """Double the Saltelli base sample N of every replicate until the widest ST interval (the
    honest replicate interval when there are replicates) of the top-ranked parameters of every
    unit's acceleration rms is below ``target_width`` (or N reaches ``max_n_base``).

    SALib's Saltelli design for 2N starts with the design for N (same seed), so only the new rows
    are run; that is checked on every doubling."""
    from ..uq.sampling import make_replicated_designs

    target, top, n_max = settings.adaptive["target_width"], settings.adaptive["top"], settings.adaptive["max_n_base"]
    rows = []
    while True:
        n_base = replicas[0][0].n_base
        widest = _widest_top_intervals(study, replicas, top)
        worst = max(widest.values())
        rows += [{"n_base": n_base, "channel": c, "widest_top_ST_interval": w, "target": target}
                 for c, w in widest.items()]
        say(f"sobol: N = {n_base}, widest top-{top} ST interval {worst:.3f} (target {target:g})")
        if worst <= target or 2 * n_base > n_max:
            break
        bigger = make_replicated_designs(study.space, settings.method, 2 * n_base, settings.seed, len(replicas),
                                         **settings.options)
        grown = []
        for (design, r), big in zip(replicas, bigger):
            n_old = design.values.shape[0]
            if not np.array_equal(big.values[:n_old], design.values):
                raise RuntimeError("Saltelli designs are not nested; cannot extend the Sobol design")
            extra = _run(study, ctx, big, execution, fail_fast, say, values=big.values[n_old:])
            r = replace(r, rms=np.concatenate([r.rms, extra.rms]),
                        band_ms=None if r.band_ms is None else np.concatenate([r.band_ms, extra.band_ms]),
                        failures=r.failures + [(i + n_old, m) for i, m in extra.failures],
                        seconds_compute=r.seconds_compute + extra.seconds_compute,
                        n_chunks_computed=r.n_chunks_computed + extra.n_chunks_computed)
            grown.append((big, r))
        replicas = grown
    return replicas, pd.DataFrame(rows)


def _quadrature_fact(study) -> dict:
    """``{"quadrature": ...}`` for a rule other than the trapezoid and ``{"refine_points": E}``
    with per-sample refinement (the defaults are not written, so that the manifests of studies
    without them are those from before the keys existed)."""
    q = study.frequency.quadrature
    out = {} if q == "trapezoid" else {"quadrature": q}
    if study.frequency.refine_points:  # each sample's own points (physics/refine.py): its rms is not the grid's
        out["refine_points"] = int(study.frequency.refine_points)
    return out


def _manifest(study, designs, runs, notes, replicas=()) -> dict:
    """Science facts only: the same inputs and seed give the same manifest on any machine."""
    out = {
        "package": "impmob_uq",
        "version": __version__,
        "study": study.name,
        "description": study.info.description,
        "study_file": study.path.name if study.path is not None else None,
        "study_sha256": study.sha256,
        "seed": study.seed,
        "frequency_grid": {"min_hz": float(study.f_hz[0]), "max_hz": float(study.f_hz[-1]),
                           "points": int(study.f_hz.size), "spacing": study.frequency.spacing,
                           **_quadrature_fact(study)},
        "designs": {
            k: {"method": d.method, "n": int(d.n_base if d.n_base else d.n_samples), "rows": int(d.n_samples),
                "seed": int(d.seed), "fingerprint": d.fingerprint(), "failures": len(runs[k].failures)}
            for k, d in designs.items()
        },
        "notes": list(notes),
        "provenance": [r.as_dict() for r in study.provenance],
    }
    for k, d in designs.items():
        if _streamed(d):  # made and summed chunk by chunk: no per-sample tables
            out["designs"][k].update({"streamed": True, "blocks_per_chunk": int(d.blocks_per_chunk),
                                      "chunk_rows": d.chunk_rows,
                                      "not_written": [f"{t}.csv" for t in sobol_streamed.NOT_WRITTEN]})
    if len(replicas) > 1:  # the randomized-QMC replicates of the Sobol' design (not written as samples)
        out["designs"]["sobol"].update({
            "replicates": len(replicas), "rows_all_replicates": int(sum(d.n_samples for d, _ in replicas)),
            "replicate_seeds": [int(d.seed) for d, _ in replicas],
            "replicate_fingerprints": [d.fingerprint() for d, _ in replicas],
            "replicate_failures": [len(r.failures) for _, r in replicas]})
    return out


def _run_info(execution, runs, timings) -> dict:
    """Facts of this run (timings, backend, host, date): ``run_info.json``, not tracked by git."""
    return {
        "backend": execution.backend,
        "n_jobs": int(execution.n_jobs),
        "scheduler_address": execution.scheduler_address,
        "seconds": {k: round(v, 3) for k, v in timings.items()},
        "seconds_compute": {k: round(r.seconds_compute, 3) for k, r in runs.items()},
        "chunks_computed": {k: r.n_chunks_computed for k, r in runs.items()},
        "platform": {"python": platform.python_version(), "machine": platform.machine(),
                     "system": platform.platform(), "numpy": np.__version__, "cpus": os.cpu_count()},
        "created": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
    }
