"""Excess of the enveloped spec over the statistic, every unit of every shipped uq study.

For each ``studies/*.toml`` of kind ``uq`` and each unit (first interface DOF), the statistic is
the study's own statistic (P95/50 ...) of a small Monte Carlo run (``--mc N``, 32 samples by default)
or, with ``--mc 0``, the nominal coupled interface acceleration PSD; it is enveloped with
the study's ``[levels]`` settings and with every entry of the trade grid (breakpoint counts x
slope limits, ``impmob_uq.levels.excess.trade_table``), and the table prints the excess
[dB grms] of the study's setting (and its excess mean square [%], averaged at the end) and of
the best entry side by side, with the wall time.

Usage: ``python benchmarks/bench_envelope_excess.py [--studies quick.toml ...] [--mc 64]
[--breakpoints 4 6 8 12 20 30] [--slopes 12 25 48 100] [--n-jobs 2]``
"""

import argparse
import re
import time
from pathlib import Path

import numpy as np

from impmob_uq.levels.envelope import EnvelopeOptions
from impmob_uq.levels.excess import TRADE_BREAKPOINTS, TRADE_SLOPES_DB_OCT, trade_table
from impmob_uq.solver import solve
from impmob_uq.study.config import load_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"


def _mc_statistics(study, n):
    """The study's statistic per unit from an n-sample Monte Carlo run (Sobol/Morris dropped)."""
    from impmob_uq.study.run import run_study

    text = re.sub(r"\[sampling\.(sobol|morris)\][^\[]*", "", study.text)
    text = re.sub(r"(\[sampling\.monte_carlo\][^\[]*?)\bn\s*=\s*\d+", rf"\g<1>n = {n}", text)
    small = load_study(text, base_dir=study.path.parent)
    result = run_study(small, quiet=True)
    return {u: result.tables[f"levels/statistic_{u}"]["statistic_g2_hz"].to_numpy(float)
            for u in (unit.name for unit in small.system.units)}, small.f_hz


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--studies", nargs="*", default=None, help="study files under studies/ (default: every uq study)")
    p.add_argument("--mc", type=int, default=32,
                   help="Monte Carlo samples for the statistic (0: the nominal PSD, whose sharp peaks make "
                        "each envelope ~20 s instead of ~3 s)")
    p.add_argument("--breakpoints", nargs="*", type=int, default=list(TRADE_BREAKPOINTS))
    p.add_argument("--slopes", nargs="*", type=float, default=list(TRADE_SLOPES_DB_OCT))
    p.add_argument("--n-jobs", type=int, default=1)
    args = p.parse_args(argv)
    paths = [STUDIES / s for s in args.studies] if args.studies else sorted(STUDIES.glob("*.toml"))
    print(f"{'study':<28} {'unit':<14} {'stat grms':>9} {'default':>23} {'ms %':>8} {'best entry':>31} {'time s':>7}")
    chosen_ms = []
    for path in paths:
        study = load_study(path)
        if study.kind != "uq":
            continue
        s = study.levels
        opts = EnvelopeOptions(max_breakpoints=s.max_breakpoints, min_slope_db_oct=s.min_slope_db_oct,
                               max_slope_db_oct=s.max_slope_db_oct, smoothing_octave=s.smoothing_octave)
        if args.mc:
            stats, f = _mc_statistics(study, args.mc)
        else:
            f = study.f_hz
            nominal = solve(study.system, f)
            stats = {}
            for u in study.system.units:
                c = nominal.channels.index(unit=u.name, quantity="accel", dof=u.interface_dofs[0])
                stats[u.name] = np.asarray(nominal.psd[:, c], dtype=float)
        for unit, stat in stats.items():
            t0 = time.perf_counter()
            tr = trade_table(f, stat, opts, breakpoints=args.breakpoints, slopes_db_oct=args.slopes,
                             n_jobs=args.n_jobs)
            dt = time.perf_counter() - t0
            c, b = tr[tr["chosen"]].iloc[0], tr[tr["best"]].iloc[0]
            default = f"{c['excess_rms_db']:+.3f} dB ({int(c['max_breakpoints'])} bp, +-{c['slope_limit_db_oct']:g})"
            best = f"{b['excess_rms_db']:+.3f} dB ({int(b['max_breakpoints'])} bp, +-{b['slope_limit_db_oct']:g})"
            ms = 100.0 * (10.0 ** (c["excess_rms_db"] / 10.0) - 1.0)  # excess mean square of the study's setting
            chosen_ms.append(ms)
            print(f"{path.name:<28} {unit:<14} {c['statistic_rms']:>9.3g} {default:>23} {ms:>8.3f} {best:>31} "
                  f"{dt:>7.1f}", flush=True)
    if chosen_ms:
        print(f"mean excess mean square of the study settings over {len(chosen_ms)} envelopes: "
              f"{np.mean(chosen_ms):.4f} %")


if __name__ == "__main__":
    main()
