"""Cost of the coupled solve against the number of interface DOFs k (issue 15 item 2).

The same carrier (a simply supported plate, 21 flexural modes + 1 rigid, viscous 2 %) with
k = 8, 48 and 192 out-of-plane interface DOFs (8 one-DOF units; 8 and 32 units of 6 DOFs, the
sizes of 6-DOF units and of four feet x 6 DOFs), no static residual and a rank-5 one. Prints,
per frequency and measured in the same run (min of repeats), the time of the interface form
(k x k solve) and of the modal (Woodbury, N x N, N = modes + residual rank) form on the numpy
path, the automatic choice, their operation counts and the largest PSD difference between
the forms. Run with one BLAS thread:  python benchmarks/bench_solver_scaling.py
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from test_woodbury import plate_system  # noqa: E402  (the tests' scaling case)

from impmob_uq.physics.coupling import choose_solve_space, solve_space_costs  # noqa: E402
from impmob_uq.solver import solve  # noqa: E402


def timeit(fn, repeat=3):
    best, out = np.inf, None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main(ks=(8, 48, 192), n_freq=200):
    f = np.geomspace(20.0, 2000.0, n_freq)
    kw = dict(include_free=False, include_modal=False, check_truncation=False, use_compiled=False)
    print(f"plate carrier, 21 modes, {n_freq} frequencies, one sample; times per frequency [us]")
    print(f"{'k':>5} {'residual':>8} {'N':>4} {'interface':>10} {'modal':>10} {'ratio':>7} {'auto':>10} "
          f"{'ops int':>10} {'ops mod':>10} {'max rel diff':>12}")
    rows = []
    for k in ks:
        for res in ("off", 5):
            system = plate_system(k, residual=res)
            idx = [system.unit_dof_indices(u.name) for u in system.units]
            nn = system.carrier.n_modes + (0 if res == "off" else res)
            t_i, r_i = timeit(lambda: solve(system, f, solve_space="interface", **kw))
            t_m, r_m = timeit(lambda: solve(system, f, solve_space="modal", **kw))
            choice = choose_solve_space(k, nn, idx)
            ops = solve_space_costs(k, nn, idx)
            err = float(np.max(np.abs(r_m.psd - r_i.psd) / np.max(np.abs(r_i.psd), axis=0)))
            print(f"{k:5d} {str(res):>8} {nn:4d} {t_i / n_freq * 1e6:10.1f} {t_m / n_freq * 1e6:10.1f} "
                  f"{t_i / t_m:7.2f} {choice:>10} {ops['interface']:10.3g} {ops['modal']:10.3g} {err:12.1e}")
            rows.append(dict(k=k, residual=res, n=nn, interface_us=t_i / n_freq * 1e6, modal_us=t_m / n_freq * 1e6,
                             choice=choice, err=err))
    return rows


if __name__ == "__main__":
    main()
