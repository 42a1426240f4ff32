"""Dask scale-out: per-task overhead and throughput per worker, against loky (issue 15 item 5).

On a Dask LocalCluster of 1 and 2 single-threaded worker processes (started once, outside the
timings, and given to the runner by its scheduler address, as a real cluster is) and on loky
with the same numbers of workers, measured in the same run, through
:func:`impmob_uq.runner.run_stream` over a Saltelli stream of the main case (60 parameters of
``bench_million.py``; a task carries its chunk's base rows):

1. **per-task overhead**, with a model that *sleeps* 1 ms per row (a stand-in for the solver that
   uses no CPU, so that the figure does not depend on the machine's load): 8 equal tasks per
   worker for each chunk size, ``overhead = (wall - ideal) x workers / tasks`` with
   ``ideal = tasks x chunk x 1 ms / workers``: serialising the task and its result, scheduling,
   the parent's bookkeeping;
2. **throughput** with the coupled solver (``studies/metop_panel_uq.toml``, rms of the 8
   interface accelerations, batches of 64 rows): samples/s per worker, against one core
   in-process;
3. the smallest chunk whose overhead is below 5 % of the task time, measured with the sleeping
   model and for the solver's measured time per sample.

BLAS is pinned to one thread per process. The machine may be shared: times are indicative.

Usage: ``python benchmarks/bench_dask.py [--chunks 16,64,256,1024] [--quick]``
"""

import os
import sys
from pathlib import Path

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
# the worker processes (loky and Dask) import the sleeping model from this folder
os.environ["PYTHONPATH"] = os.pathsep.join([str(HERE)] + [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p])

import argparse  # noqa: E402
import logging  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from bench_million import load_case, sixty_parameters  # noqa: E402

from impmob_uq.runner import FunctionContext, Reduction, RunContext, run_stream  # noqa: E402
from impmob_uq.uq.sampling import saltelli_stream  # noqa: E402

#: the sleeping model's cost per row [s]
SLEEP_PER_ROW = 1e-3


def sleeper(x):
    """A model that sleeps SLEEP_PER_ROW per row and returns zeros (no CPU used)."""
    time.sleep(SLEEP_PER_ROW * x.shape[0])
    return np.zeros((x.shape[0], 1))


class Prefix:
    """The first ``n`` rows of a stream (a row source for :func:`run_stream`)."""

    def __init__(self, stream, n):
        self.stream, self.n_samples = stream, int(n)

    def rows(self, a, b):
        return self.stream.rows(a, b)

    def fingerprint(self):
        return self.stream.fingerprint() + str(self.n_samples)


def timed(ctx, source, chunk, backend, workers, address, outputs=None):
    t = time.perf_counter()
    run = run_stream(ctx, source, outputs=outputs, chunk_size=chunk, batch_size=64, n_jobs=workers,
                     backend=backend, scheduler_address=address, progress=False)
    return time.perf_counter() - t, run


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--chunks", default="16,64,256,1024", help="chunk sizes of the overhead runs [rows]")
    ap.add_argument("--solver-chunks", default="256,1024", help="chunk sizes of the solver runs [rows]")
    ap.add_argument("--tasks-per-worker", type=int, default=8)
    ap.add_argument("--quick", action="store_true", help="fewer chunk sizes and tasks")
    args = ap.parse_args(argv)
    chunks = [int(c) for c in args.chunks.split(",")]
    solver_chunks = [int(c) for c in args.solver_chunks.split(",")]
    per_worker = args.tasks_per_worker
    if args.quick:
        chunks, solver_chunks, per_worker = [16, 256], [256], 4

    from dask.distributed import LocalCluster

    system, f, label = load_case("study")
    space, bindings = sixty_parameters(system)
    ctx = RunContext(system, bindings, f, Reduction(include_free=False, include_modal=False))
    outs = ctx.channels.indices(quantity="accel")
    need = max(chunks + solver_chunks) * per_worker * 2
    n_base = 1 << int(np.ceil(np.log2(need / (2 * space.dimension + 2))))
    stream = saltelli_stream(space, n_base, 1, calc_second_order=True)
    import bench_dask  # this file as a module: the workers import the model by that name, not __main__

    sleepy = FunctionContext(bench_dask.sleeper, ("y",))

    # one core in-process: the solver's time per sample (after the JIT warm-up)
    timed(ctx, Prefix(stream, 256), 256, "sequential", 1, None, outs)
    _, run_seq = timed(ctx, Prefix(stream, 2048), 1024, "sequential", 1, None, outs)
    per_sample = run_seq.seconds["chunks"] / 2048
    print(f"case: {label}; {space.dimension} parameters; rms of {len(outs)} accelerations; {len(f)} frequencies")
    print(f"in-process, one core: {per_sample * 1e3:.3f} ms/sample ({1 / per_sample:.0f} samples/s), of which "
          f"making the rows {run_seq.seconds['design'] / 2 * 1e3:.0f} ms per 1024-row chunk\n")

    over, thr = {}, {}
    clusters = {}
    try:
        for workers in (1, 2):
            cl = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None,
                              scheduler_kwargs={"dashboard": False, "dashboard_address": "127.0.0.1:0"},
                              silence_logs=logging.ERROR,
                              env={"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1",
                                   "PYTHONPATH": os.environ["PYTHONPATH"]})
            clusters[workers] = cl
            for backend in ("loky", "dask"):
                address = cl.scheduler_address if backend == "dask" else None
                timed(sleepy, Prefix(stream, 4 * workers), 1, backend, workers, address)  # warm-up
                for chunk in chunks:
                    n_tasks = per_worker * workers
                    wall, _ = timed(sleepy, Prefix(stream, chunk * n_tasks), chunk, backend, workers, address)
                    ideal = n_tasks * chunk * SLEEP_PER_ROW / workers
                    o = max(wall - ideal, 0.0) * workers / n_tasks
                    over[backend, workers, chunk] = o
                    print(f"{backend:4s} {workers} worker(s), chunk {chunk:5d} rows, sleeping model: overhead "
                          f"{o * 1e3:7.1f} ms per task = {100 * o / (chunk * SLEEP_PER_ROW):5.1f} % of a "
                          f"{chunk * SLEEP_PER_ROW * 1e3:.0f} ms task")
                timed(ctx, Prefix(stream, 64 * workers), 64, backend, workers, address, outs)  # JIT in the workers
                for chunk in solver_chunks:
                    rows = chunk * per_worker * workers
                    wall, _ = timed(ctx, Prefix(stream, rows), chunk, backend, workers, address, outs)
                    thr[backend, workers, chunk] = rows / wall / workers
                    print(f"{backend:4s} {workers} worker(s), chunk {chunk:5d} rows, coupled solver: "
                          f"{rows / wall / workers:6.0f} samples/s per worker ({rows} rows in {wall:.1f} s; "
                          f"one core in-process {1 / per_sample:.0f})")
    finally:
        for cl in clusters.values():
            cl.close()
        from joblib.externals.loky import get_reusable_executor

        get_reusable_executor().shutdown(wait=True)

    print("\nchunk size for overhead < 5 % of the task time:")
    for backend in ("loky", "dask"):
        for workers in (1, 2):
            ok = [c for c in chunks if over[backend, workers, c] < 0.05 * c * SLEEP_PER_ROW]
            o_max = max(over[backend, workers, c] for c in chunks)
            solver_min = int(np.ceil(o_max / (0.05 * per_sample)))
            best = max(thr[backend, workers, c] for c in solver_chunks)
            print(f"  {backend:4s} {workers} worker(s): sleeping model (1 ms/row): smallest chunk tested "
                  f"{min(ok) if ok else 'none'}; overhead up to {o_max * 1e3:.1f} ms per task -> with the solver "
                  f"({per_sample * 1e3:.2f} ms/sample) chunk >= {solver_min} rows; best {best:.0f} samples/s per worker")


if __name__ == "__main__":
    main()
