"""A million-evaluation Sobol' study of the main case, streamed (issue 15 item 4).

The system and frequency grid of ``studies/metop_panel_uq.toml`` (8 units / 13 modes on the
CalculiX panel carrier) or, with ``--system paper``, the MetOp-size model of the paper
(1 + 21 carrier modes, 1200 frequencies); 60 parameters: the frequency, Q and effective-mass
factor of each of the 13 unit modes (39) and the frequency factors of the first 21 carrier modes.
Saltelli with second order, N = 8192: N (2 x 60 + 2) = 999,424 model runs. Outputs: the rms of
the 8 interface accelerations, no PSDs, no bands.

The run is :func:`impmob_uq.runner.run_sobol_streamed`: each worker writes its chunk's rows from
the chunk's base rows, solves them in batches, keeps the 8 rms values per row; the chunk goes to
the chunk store and then, in chunk order, into the Sobol' sums (S1, ST, S2 with bootstrap
half-widths). Printed: rows, parameters, chunk size, wall time, samples/s per worker, peak RSS
(parent, each worker), the time split (design, solve, reduce in the workers; Sobol' sums,
estimation, store in the parent) and, measured in the same run, the in-memory path (SALib's
sampler, ``run_design``, ``sobol_indices_vectorized``) on a 1/64 subset (N / 64), scaled by 64,
with the streamed indices of that subset checked against it (1e-12).

BLAS is pinned to one thread per process. The machine may be shared: times are indicative.

Usage: ``python benchmarks/bench_million.py [--n-base 8192] [--n-jobs 2] [--blocks-per-chunk 32]
[--batch-size 64] [--system study|paper] [--store DIR] [--quick]``
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import resource  # noqa: E402
import shutil  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from impmob_uq.runner import ChunkStore, Reduction, RunContext, estimate_run, run_design, run_sobol_streamed  # noqa: E402
from impmob_uq.stats.sobol import sobol_indices_vectorized  # noqa: E402
from impmob_uq.uq.apply import bind  # noqa: E402
from impmob_uq.uq.distributions import LogNormal, LogUniform, Uniform  # noqa: E402
from impmob_uq.uq.parameters import ParameterSpace, UncertainParameter  # noqa: E402
from impmob_uq.uq.sampling import make_design, saltelli_stream  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def sixty_parameters(system, n_carrier=21):
    """13 unit frequencies, 13 unit Q, 13 unit effective masses, ``n_carrier`` carrier frequencies."""
    ps, targets = [], []
    for u in system.units:
        for i in range(u.n_modes):
            ps.append(UncertainParameter(f"{u.name}.f{i + 1}", LogNormal.from_cov(1.0, 0.12), target="t", mode="factor"))
            targets.append((f"unit:{u.name}.frequency[{i + 1}]", "factor"))
            ps.append(UncertainParameter(f"{u.name}.Q{i + 1}", LogUniform(10, 50), target="t", mode="value"))
            targets.append((f"unit:{u.name}.q[{i + 1}]", "value"))
            ps.append(UncertainParameter(f"{u.name}.m{i + 1}", Uniform(0.85, 1.15), target="t", mode="factor"))
            targets.append((f"unit:{u.name}.mass[{i + 1}]", "factor"))
    first = 1 if system.carrier.natural_frequency_hz[0] < 1.0 else 0  # skip a rigid-body mode
    for i in range(first, first + n_carrier):
        ps.append(UncertainParameter(f"carrier.f{i + 1}", LogNormal.from_cov(1.0, 0.05), target="t", mode="factor"))
        targets.append((f"carrier.frequency[{i + 1}]", "factor"))
    space = ParameterSpace(ps)
    return space, bind(system, space.names, [t for t, _ in targets], [m for _, m in targets])


def load_case(which):
    if which == "paper":
        from impmob_uq.paper_data import metop_like_system

        return metop_like_system(), np.geomspace(20.0, 2000.0, 1200), "MetOp-size model (paper_data)"
    from impmob_uq import load_study

    st = load_study(ROOT / "studies" / "metop_panel_uq.toml")
    return st.system, st.f_hz, "studies/metop_panel_uq.toml"


def _vm(pid, field):
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024.0  # MB
    except OSError:
        pass
    return float("nan")


def worker_peaks_mb():
    """Peak RSS (VmHWM) of each live child process (the loky workers)."""
    import psutil

    return [_vm(c.pid, "VmHWM") for c in psutil.Process().children(recursive=True)]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n-base", type=int, default=8192)
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--blocks-per-chunk", type=int, default=32)
    ap.add_argument("--batch-size", type=int, default=64)
    ap.add_argument("--system", choices=("study", "paper"), default="study")
    ap.add_argument("--store", default=None, help="chunk folder (default: a temporary folder, removed)")
    ap.add_argument("--resume", action="store_true", help="continue the chunks in --store")
    ap.add_argument("--subset", type=int, default=64, help="baseline on N / SUBSET, scaled")
    ap.add_argument("--quick", action="store_true", help="N = 512")
    ap.add_argument("--seed", type=int, default=20240611)
    args = ap.parse_args(argv)
    n_base = 512 if args.quick else args.n_base

    system, f, label = load_case(args.system)
    space, bindings = sixty_parameters(system)
    ctx = RunContext(system, bindings, f, Reduction(include_free=False, include_modal=False))
    outs = ctx.channels.indices(quantity="accel")
    k = space.dimension
    t0 = time.perf_counter()
    stream = saltelli_stream(space, n_base, args.seed, calc_second_order=True)
    t_base = time.perf_counter() - t0
    chunk_rows = args.blocks_per_chunk * stream.step
    print(f"case: {label}: {system.carrier.n_modes} carrier modes, {len(system.units)} units / "
          f"{sum(u.n_modes for u in system.units)} modes, {len(f)} frequencies")
    print(f"Sobol' (Saltelli, second order): {k} parameters, N = {n_base} -> {stream.n_samples:,} rows; "
          f"outputs: rms of {len(outs)} interface accelerations")
    print(f"chunk: {args.blocks_per_chunk} base blocks = {chunk_rows} rows ({-(-stream.n_samples // chunk_rows)} "
          f"chunks), solve batch {args.batch_size} rows, {args.n_jobs} loky workers")

    tmp = None
    if args.store is None:
        tmp = tempfile.mkdtemp(prefix="impmob_million_")
        folder = Path(tmp) / "chunks"
    else:
        folder = Path(args.store)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    t0 = time.perf_counter()
    res, run = run_sobol_streamed(ctx, stream, outputs=outs, blocks_per_chunk=args.blocks_per_chunk,
                                  batch_size=args.batch_size, n_jobs=args.n_jobs, backend="loky",
                                  store=ChunkStore(folder), resume=args.resume, progress=True)
    wall = time.perf_counter() - t0
    parent_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    workers_mb = worker_peaks_mb()
    disk_mb = sum(p.stat().st_size for p in folder.glob("chunk_*.npz")) / 2**20
    n = stream.n_samples
    s, sp = run.seconds, run.seconds_parent
    print(f"\nstreamed run: {n:,} rows in {wall:.1f} s wall ({wall / 60:.2f} min; target 10 min)"
          f"{'' if run.n_chunks_read == 0 else f', {run.n_chunks_read} chunks read back'}")
    print(f"  throughput: {n / wall:,.0f} samples/s, {n / wall / args.n_jobs:,.0f} samples/s per worker "
          f"(wall); {n / max(s['chunks'], 1e-9) * run.n_chunks_computed / run.n_chunks:,.0f} samples/s per busy "
          f"worker ({s['chunks'] / max(n * run.n_chunks_computed / run.n_chunks, 1) * 1e3:.3f} ms/sample)")
    print(f"  peak RSS: parent {parent_mb:.0f} MB (before the run {rss0:.0f} MB), workers "
          f"{', '.join(f'{m:.0f}' for m in workers_mb)} MB, total {parent_mb + sum(workers_mb):.0f} MB "
          "(target < 2 GB)")
    print(f"  chunk store: {disk_mb:.0f} MB on disk")
    print("  time split (workers, summed over workers):")
    print(f"    design rows {s['design']:8.1f} s   solve {s['solve']:8.1f} s   reduce {s['reduce']:8.1f} s")
    print(f"  parent: base sequence {t_base:.2f} s, Sobol' sums {sp['consume']:.1f} s, estimation "
          f"{sp.get('estimate', float('nan')):.2f} s, store writes/reads {sp['store']:.1f} s")
    j = int(np.nanargmax(res.ST[:, 0]))
    print(f"  e.g. {ctx.channels.names[outs[0]]}: top ST {res.names[j]} = {res.ST[j, 0]:.3f} "
          f"+/- {res.ST_conf[j, 0]:.3f}, sum S1 = {np.nansum(res.S1[:, 0]):.3f}")

    # baseline: the in-memory path on N / subset, scaled
    nb = max(2, n_base // args.subset)
    t0 = time.perf_counter()
    d = make_design(space, "saltelli", nb, args.seed, calc_second_order=True)
    t_design = time.perf_counter() - t0
    t0 = time.perf_counter()
    r = run_design(ctx, d.values, chunk_size=args.batch_size, n_jobs=args.n_jobs, progress=False)
    t_run = time.perf_counter() - t0
    t0 = time.perf_counter()
    ref = sobol_indices_vectorized(r.rms[:, outs], space.to_salib_problem(), calc_second_order=True)
    t_est = time.perf_counter() - t0
    sub, _ = run_sobol_streamed(ctx, saltelli_stream(space, nb, args.seed, calc_second_order=True), outputs=outs,
                                blocks_per_chunk=args.blocks_per_chunk, batch_size=args.batch_size,
                                n_jobs=args.n_jobs, progress=False)
    diff = max(float(np.nanmax(np.abs(getattr(sub, key) - getattr(ref, key)))) for key in ("S1", "ST", "S1_conf", "ST_conf"))
    scale = n_base / nb
    est = estimate_run(ctx, n, chunk_size=args.batch_size, n_jobs=args.n_jobs, include_design=True,
                       include_summaries=False, store=False, label="in-memory")
    print(f"\nbaseline, in-memory path on N = {nb} ({d.n_samples:,} rows), scaled x{scale:g}:")
    print(f"  SALib sampler {t_design:.2f} s -> {t_design * scale:.0f} s; run_design {t_run:.1f} s -> "
          f"{t_run * scale:.0f} s; estimator (S1, ST) {t_est:.2f} s -> {t_est * scale:.0f} s; "
          f"total -> {(t_design + t_run + t_est) * scale / 60:.1f} min")
    print(f"  its memory at N = {n_base}: about {est.memory_bytes / 2**30:.1f} GiB (design and rms of every "
          f"channel held), against the streamed run's {(parent_mb + sum(workers_mb)) / 1024:.2f} GiB")
    print(f"  streamed vs in-memory on the subset: max |difference| of S1, ST and half-widths {diff:.1e} "
          "(expected <= 1e-12)")
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=True)
    if tmp is not None:
        shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
