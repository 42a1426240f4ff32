"""``impmob-uq``: the command line. A thin leaf over the Python API.

``run`` is ``load_study -> run_study -> write_results`` and a printed summary, for every study
kind; ``validate`` is ``load_study`` and the study's own description. Subcommands: ``run``,
``validate``, ``nominal``, ``report``, ``carrier build``, ``list``. User errors print one clear
``error:`` message
(no traceback) and exit with status 2.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path

from . import __version__
from .errors import ImpmobError

EXIT_USER_ERROR = 2


def shipped_studies_dir() -> Path:
    """The repository's ``studies/`` folder (next to the package in a source checkout)."""
    return Path(__file__).resolve().parents[1] / "studies"


def resolve_study(arg: str) -> Path:
    """A study path, or the name of a shipped study (``quick`` -> ``studies/quick.toml``)."""
    p = Path(arg)
    if p.is_file():
        return p
    for cand in (shipped_studies_dir() / arg, shipped_studies_dir() / f"{arg}.toml",
                 shipped_studies_dir() / arg / f"{arg}.toml"):
        if cand.is_file():
            return cand
    raise ImpmobError(f"study {arg!r}: no such file, and not a shipped study (see 'impmob-uq list')")


def cmd_run(args) -> int:
    """``run``: load the study, compute its result, write the results folder, print the summary.

    The same four steps for every study kind (the study object knows what it computes)."""
    import shutil

    from .io.results import write_results
    from .study.config import load_study
    from .study.run import run_study

    study = load_study(resolve_study(args.study))
    out_root = Path(args.output_dir)
    chunk_dir = out_root / f".{study.name}.chunks"
    if args.backend == "dask" and args.scheduler is None and args.jobs is None:
        args.jobs = 2
    result = run_study(
        study, n_monte_carlo=args.n_mc, n_sobol=args.n_sobol, n_morris=args.n_morris, n_jobs=args.jobs,
        backend=args.backend, scheduler_address=args.scheduler, resume=args.resume, chunk_dir=chunk_dir,
        quiet=args.quiet, fail_fast=args.fail_fast,
    )
    folder = write_results(result, out_root, report=not args.no_report, quiet=args.quiet)
    shutil.rmtree(chunk_dir, ignore_errors=True)
    if not args.quiet:
        for note in getattr(result, "notes", ()):
            print(f"note: {note}", file=sys.stderr)
        print()
        print(format_summary(result.summary))
        n_fail = getattr(result, "n_failures", 0)
        print(f"\nresults written to {folder}"
              + (f" ({n_fail} failed samples, see failures.csv)" if n_fail else ""))
    return 0


#: columns of an uncertainty study's closing summary, in print order
SUMMARY_COLUMNS = ("load_case", "unit", "nominal_grms", "P95_grms", "mpe_grms", "qualification_grms", "blanket_grms",
                   "overtest_db", "top_parameter")


def format_summary(df) -> str:
    """The closing summary table: per unit nominal / P95 / qualification grms and top parameter for
    an uncertainty study; the result's own summary table for the other kinds."""
    cols = [c for c in SUMMARY_COLUMNS if c in df.columns]
    if cols in ([], ["unit"]):
        cols = list(df.columns)
    return df[cols].to_string(index=False, float_format=lambda v: f"{v:.3g}")


def cmd_validate(args) -> int:
    """``validate``: read the study of any kind, report every problem at once or describe it."""
    from .study.config import load_study

    study = load_study(resolve_study(args.study))
    print(study.describe())
    print("valid")
    return 0


def cmd_nominal(args) -> int:
    import numpy as np
    import pandas as pd

    from .solver import solve
    from .study.config import load_study

    study = load_study(resolve_study(args.study))
    if not hasattr(study, "system"):
        raise ImpmobError(f"study {study.name!r} is a {study.kind!r} study; 'nominal' needs a coupled system "
                          "(an uncertainty study, kind 'uq'): use 'impmob-uq run'")
    res = solve(study.system, study.f_hz)
    table = res.rms_table()[["channel", "rms", "rms_unit"]]
    print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    if args.output:
        out = Path(args.output)
        out.parent.mkdir(parents=True, exist_ok=True)
        df = pd.DataFrame(res.psd, columns=res.channels.names)
        df.insert(0, "f_hz", np.asarray(study.f_hz))
        tmp = out.with_suffix(out.suffix + ".tmp")
        df.to_csv(tmp, index=False, float_format="%.6g")
        tmp.replace(out)
        print(f"nominal PSDs written to {out}")
    return 0


def cmd_report(args) -> int:
    from .study.report import build_report

    folder = Path(args.results)
    if not (folder / "manifest.json").is_file():
        raise ImpmobError(f"results folder {str(folder)!r}: no manifest.json; expected a finished run's folder")
    html, md = build_report(folder, pdf=True)
    print(f"report written to {html} and {md}")
    return 0


def cmd_list(args) -> int:
    d = shipped_studies_dir()
    paths = sorted(d.glob("*.toml")) + sorted(d.glob("*/*.toml"))
    if not paths:
        print(f"no shipped studies found in {d}")
        return 0
    for p in paths:
        try:
            cfg = tomllib.loads(p.read_text())
            s = cfg.get("study", {})
            desc = s.get("description", "")
            kind = s.get("kind", "uq")
        except (tomllib.TOMLDecodeError, OSError):
            desc, kind = "(unreadable)", "?"
        print(f"{str(p.relative_to(d.parent)):45s} {kind:15s} {desc}")
    return 0


def cmd_carrier_build(args) -> int:
    """``carrier build``: build (or find in the cache) the FE carrier of a study and print its checks."""
    from .study.config_fe_carrier import build_study_carrier

    carrier, info = build_study_carrier(resolve_study(args.study), out=args.out, rebuild=args.rebuild)
    print(("carrier from the cache: " if info["hit"] else "carrier built: ") + str(info["cache_path"]))
    for line in info["report_lines"]:
        print(f"  {line}")
    print(f"{carrier.n_modes} modes, DOFs {list(carrier.dof_labels)}, base directions {list(carrier.direction_labels)}")
    if info["written"] is not None:
        print(f"carrier file written to {info['written']}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="impmob-uq", description=(
        "Coupled random-vibration environment of spacecraft equipment (impedance/mobility) with "
        "uncertainty quantification."))
    ap.add_argument("--version", action="version", version=f"impmob_uq {__version__}")
    sub = ap.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a study and write its results folder")
    r.add_argument("study", help="study file, or the name of a shipped study (see 'list')")
    r.add_argument("-o", "--output-dir", default="results", help="folder for results/<study>/ (default: results)")
    r.add_argument("--n-mc", type=int, default=None, metavar="N", help="Monte Carlo sample size (overrides the file)")
    r.add_argument("--n-sobol", type=int, default=None, metavar="N", help="Sobol base sample N (a power of two)")
    r.add_argument("--n-morris", type=int, default=None, metavar="N", help="Morris trajectories")
    r.add_argument("-j", "--jobs", type=int, default=None, metavar="N", help="parallel workers")
    r.add_argument("--backend", choices=("loky", "dask"), default=None, help="parallel backend (default loky)")
    r.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="Dask scheduler address, e.g. tcp://10.0.0.1:8786 (with --backend dask)")
    r.add_argument("--resume", action="store_true", help="continue an interrupted run from its finished chunks")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    r.add_argument("--fail-fast", action="store_true", help="stop at the first failed sample")
    r.add_argument("--no-report", action="store_true", help="skip the plots and HTML/Markdown report")
    r.set_defaults(func=cmd_run)

    v = sub.add_parser("validate", help="check a study file without running it")
    v.add_argument("study")
    v.set_defaults(func=cmd_validate)

    n = sub.add_parser("nominal", help="nominal deterministic coupled response only (fast)")
    n.add_argument("study")
    n.add_argument("-o", "--output", default=None, help="CSV file for the nominal PSDs")
    n.set_defaults(func=cmd_nominal)

    p = sub.add_parser("report", help="rebuild the plots and report of a finished results folder")
    p.add_argument("results", help="results folder, e.g. results/metop_panel_uq")
    p.set_defaults(func=cmd_report)

    c = sub.add_parser("carrier", help="the carrier of a study from the analyst's FE model")
    csub = c.add_subparsers(dest="carrier_command", required=True)
    cb = csub.add_parser("build", help="build (or find in the cache) the FE carrier and print its checks")
    cb.add_argument("study", help="study file whose [carrier] is an FE kind (e.g. kind = 'calculix')")
    cb.add_argument("--out", default=None, metavar="FILE", help="also write the carrier file here")
    cb.add_argument("--rebuild", action="store_true", help="run the FE model even when the cache holds it")
    cb.set_defaults(func=cmd_carrier_build)

    ls = sub.add_parser("list", help="list the shipped studies")
    ls.set_defaults(func=cmd_list)
    return ap


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except ImpmobError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except OSError as exc:  # e.g. an output folder that cannot be written
        print(f"error: {exc}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("interrupted; no results folder was published (use --resume to continue)", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
