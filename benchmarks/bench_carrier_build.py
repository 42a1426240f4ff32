"""Benchmark of the carrier build from the analyst's CalculiX deck (issue 14, "Speed").

Prints, measured in the same run, with one ccx thread:

* the build time of the small test deck (tests/data/fe_deck/cantilever.inp: 32 B32 beams,
  two interface points, modes to 500 Hz);
* the build time of a ~20k-DOF deck: the MetOp-size S8R panel (1.2 x 0.9 m, 26.8 kg, f1 116.6 Hz,
  loss factor 0.04) on a 40 x 30 mesh (3741 shell nodes, 22 446 DOFs), three interface points,
  modes to 6 kHz (3x the 2 kHz top analysis frequency);
* the second, cached call of each (the UQ run's path: the carrier file is read, no ccx).

Run:  python benchmarks/bench_carrier_build.py
"""

import tempfile
import time
from pathlib import Path

from impmob_uq.fe.attachments import interface_spring_lines
from impmob_uq.fe.carrier import interface_nodes
from impmob_uq.fe.panel import PanelMesh, SandwichPanel, n_elements, panel_deck_lines
from impmob_uq.fe.user_deck import InterfacePoint
from impmob_uq.io.carrier_cache import cached_deck_carrier

ROOT = Path(__file__).resolve().parents[1]
BEAM = ROOT / "tests" / "data" / "fe_deck" / "cantilever.inp"


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def bench(name, deck, points, fmax, cache, **kw):
    t1, (car, meta, hit1) = timed(lambda: cached_deck_carrier(deck, points, fmax, cache_dir=cache, **kw))
    t2, (_, _, hit2) = timed(lambda: cached_deck_carrier(deck, points, fmax, cache_dir=cache, **kw))
    rep = meta["report"]
    print(f"{name}: build {t1:.2f} s (ccx {rep['wall_s']:.2f} s wall, nev {rep['nev']}, {car.n_modes} modes to "
          f"{fmax:g} Hz); cached call {1e3 * t2:.1f} ms (hit: {hit2}, first call hit: {hit1})")
    for line in meta["report_lines"]:
        print(f"    {line}")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        bench("cantilever (65 nodes, 390 DOFs)", BEAM,
              [InterfacePoint("TIP", position_m=(1, 0, 0), dofs=("y", "z")), InterfacePoint("MID", node=33)],
              500.0, tmp / "c1", directions=("y", "z"), damping=0.01)
        panel = SandwichPanel.from_first_frequency(1.2, 0.9, 26.8, 116.6, 0.02, loss_factor=0.04,
                                                   n_elements_x=40, n_elements_y=30)
        pts = {"A.z": (0.3, 0.24), "B.z": (0.6, 0.45), "C.z": (0.9, 0.66)}
        nodes = interface_nodes(panel, pts)
        deck = tmp / "panel_40x30.inp"
        deck.write_text("\n".join(panel_deck_lines(panel) + interface_spring_lines(nodes, n_elements(panel) + 1))
                        + "\n")
        n_nodes = PanelMesh(panel).nodes()[0].size
        bench(f"S8R panel 40 x 30 ({n_nodes} nodes, {6 * n_nodes} DOFs)", deck,
              [InterfacePoint(k.split(".")[0], position_m=(*xy, 0.0)) for k, xy in pts.items()], 6000.0,
              tmp / "c2", directions=("z",))


if __name__ == "__main__":
    main()
