"""The main study's own wall time: sampling against post-processing (issue 15 item 6).

Runs the README's main command (``impmob-uq run metop_panel_uq -j 2``) into a temporary folder,
``--repeat`` times, and prints per run, from the CLI's phase lines and ``run_info.json``:

* ``sampling``: the Monte Carlo and Sobol' designs (``run_info.json`` ``seconds``);
* ``summaries+levels``: percentiles, statistics, Sobol' and Morris tables, computed while the
  worker processes derive the units' envelopes, margins and force limits;
* ``figures``, ``pdf``: the report's figures and documents (worker processes), Chromium's PDF;
* ``writing``: the whole write of the results folder (tables, designs, report);
* ``post``: ``summaries+levels + writing``, and ``post/sampling``, the issue's ratio (target
  <= 1: post-processing no slower than the sampling itself).

With ``--against DIR`` it runs the same command with ``PYTHONPATH=DIR`` first (a checkout of
another release, e.g. ``git worktree add /tmp/old <commit>``), so both are measured back to
back on the same machine; its phase names may differ (the summaries and the levels were two
phases before they overlapped). Nothing is written under the project.

Run:  python benchmarks/bench_main_study.py [--repeat N] [--jobs J] [--against DIR]
"""

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

PHASE = re.compile(r"^(?P<label>.+?) \.\.\. done in (?P<s>[0-9.]+) s$", re.M)
COLUMNS = ("sampling", "summaries+levels", "figures", "pdf", "writing", "post", "post/sampling")


def _measure(jobs: int, pythonpath: str | None) -> dict:
    env = dict(os.environ)
    if pythonpath:
        env["PYTHONPATH"] = pythonpath
    with tempfile.TemporaryDirectory(prefix="bench-main-") as out:
        proc = subprocess.run([sys.executable, "-m", "impmob_uq.cli", "run", "metop_panel_uq", "-j", str(jobs),
                               "-o", out], capture_output=True, text=True, env=env, cwd=out)
        if proc.returncode != 0:
            raise SystemExit(f"the run failed (exit {proc.returncode}):\n{proc.stderr[-2000:]}")
        info = json.loads((Path(out) / "metop_panel_uq" / "run_info.json").read_text())
    phases = {m["label"]: float(m["s"]) for m in PHASE.finditer(proc.stderr)}

    def phase(prefix):
        return sum(v for k, v in phases.items() if k.startswith(prefix))

    row = {"sampling": info["seconds"].get("monte_carlo", 0.0) + info["seconds"].get("sobol", 0.0)}
    row["summaries+levels"] = phase("summaries") + phase("levels")  # one phase now, two before
    row["figures"] = phase("report: figures")
    row["pdf"] = phase("report: PDF")
    row["writing"] = phase("writing")
    row["post"] = row["summaries+levels"] + row["writing"]
    row["post/sampling"] = row["post"] / row["sampling"]
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--against", help="a checkout of another release, run first with PYTHONPATH")
    a = ap.parse_args()
    print(f"{'run':<12}" + "".join(f"{c:>18}" for c in COLUMNS))
    for _ in range(a.repeat):
        for label, path in ([("against", a.against)] if a.against else []) + [("this", None)]:
            row = _measure(a.jobs, path)
            print(f"{label:<12}" + "".join(f"{row[c]:>18.2f}" for c in COLUMNS), flush=True)


if __name__ == "__main__":
    main()
