"""Benchmark of the Nastran bridge (issue 14, "Speed"): deck conversion, carrier build, OP2 read.

Prints, measured in the same run, with one ccx thread:

* the shipped bus deck (studies/bus_bdf/bus.bdf, mm-N-t; 401 GRIDs, 388 shells, 32 bars,
  8 RBE2/RBE3): pyNastran read + conversion to CalculiX, then the carrier build at the eight box
  grids (x, y, z; modes to 600 Hz) and the cached second call (the UQ run's path: no ccx);
* a ~20k-DOF deck written here: a 1.2 x 0.9 m aluminium plate of 56 x 58 CQUAD4 (3366 GRIDs,
  20 196 DOFs) with four CBAR stiffeners, clamped edges and three CONM2 boxes on RBE2 spiders,
  converted (CONM2s left out) and built as a carrier at the three box grids (z; modes to 2 kHz);
* reading the real NX OP2 (tests/data/nastran/plate_py.op2, 231 GRIDs, 10 modes).

Measured (shared 2-core machine, 2026-12-16): bus conversion 0.06 s, carrier build 20.6 s (29
modes), cached call 9 ms; plate conversion 0.19 s, carrier build 339 s (153 modes, nev 193),
cached call 71 ms; OP2 read 144 ms. The UQ run reads the cached carrier file only.

Run:  python benchmarks/bench_nastran.py
"""

import tempfile
import time
from pathlib import Path

from impmob_uq.fe.nastran_bdf import convert_bdf
from impmob_uq.fe.nastran_op2 import read_op2_modes
from impmob_uq.fe.user_deck import InterfacePoint
from impmob_uq.io.carrier_cache import cached_deck_carrier

ROOT = Path(__file__).resolve().parents[1]


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def _r(x: float) -> str:
    """A real number as Nastran reads it (with a decimal point)."""
    s = f"{x:.8g}"
    return s if "." in s or "e" in s else s + "."


def plate_deck(path: Path, nx: int = 56, ny: int = 58) -> list[int]:
    """The ~20k-DOF stiffened plate (m-N-s); returns the box grids."""
    lx, ly = 1.2, 0.9
    lines = ["SOL 103", "CEND", "SPC = 1", "BEGIN BULK", "PSHELL,1,1,0.003,1", "MAT1,1,7.e10,,0.33,2700.",
             "PBARL,2,1,,BAR", ",0.01,0.03"]

    def gid(i, j):
        return j * (nx + 1) + i + 1

    for j in range(ny + 1):
        for i in range(nx + 1):
            lines.append(f"GRID,{gid(i, j)},,{_r(i * lx / nx)},{_r(j * ly / ny)},0.")
    eid = 1
    for j in range(ny):
        for i in range(nx):
            lines.append(f"CQUAD4,{eid},1,{gid(i, j)},{gid(i + 1, j)},{gid(i + 1, j + 1)},{gid(i, j + 1)}")
            eid += 1
    for j in (ny // 5, 2 * ny // 5, 3 * ny // 5, 4 * ny // 5):
        for i in range(nx):
            lines.append(f"CBAR,{eid},2,{gid(i, j)},{gid(i + 1, j)},0.,0.,1.")
            eid += 1
    edge = sorted({gid(i, j) for i in range(nx + 1) for j in (0, ny)} | {gid(i, j) for j in range(ny + 1)
                                                                          for i in (0, nx)})
    for k in range(0, len(edge), 6):
        lines.append("SPC1,1,123456," + ",".join(str(g) for g in edge[k:k + 6]))
    boxes = []
    g = gid(nx, ny) + 1
    for b, (fx, fy) in enumerate(((0.25, 0.3), (0.5, 0.55), (0.75, 0.7))):
        i, j = int(fx * nx), int(fy * ny)
        feet = [gid(i, j), gid(i + 2, j), gid(i + 2, j + 2), gid(i, j + 2)]
        lines.append(f"GRID,{g},,{_r((i + 1) * lx / nx)},{_r((j + 1) * ly / ny)},0.02")
        lines.append(f"RBE2,{90001 + b},{g},123456," + ",".join(str(f) for f in feet))
        lines.append(f"CONM2,{91001 + b},{g},,5.")
        boxes.append(g)
        g += 1
    lines.append("ENDDATA")
    path.write_text("\n".join(lines) + "\n")
    return boxes


def bench_deck(name, bdf, units, points, fmax, work, **kw):
    tc, conv = timed(lambda: convert_bdf(bdf, work / "deck", units=units, conm2="skip"))
    n_grid = len(conv.grid_ids)
    print(f"{name}: {n_grid} GRIDs ({6 * n_grid} DOFs), elements {conv.element_counts}; pyNastran read + "
          f"conversion {tc:.2f} s")
    t1, (car, meta, hit1) = timed(lambda: cached_deck_carrier(conv.inp_path, points, fmax, cache_dir=work / "cache",
                                                              damping=0.02, damping_model="viscous", **kw))
    t2, (_, _, hit2) = timed(lambda: cached_deck_carrier(conv.inp_path, points, fmax, cache_dir=work / "cache",
                                                         damping=0.02, damping_model="viscous", **kw))
    rep = meta["report"]
    print(f"    carrier build {t1:.2f} s (ccx {rep['wall_s']:.2f} s wall, nev {rep['nev']}, {car.n_modes} modes to "
          f"{fmax:g} Hz); cached call {1e3 * t2:.1f} ms (hit: {hit2}, first call hit: {hit1})")


def main():
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        bus = ROOT / "studies" / "bus_bdf" / "bus.bdf"
        conv = convert_bdf(bus, tmp / "probe", units="mm-N-t", conm2="skip")
        pts = [InterfacePoint(f"B{k + 1}", node=c[1], dofs=("x", "y", "z")) for k, c in enumerate(conv.conm2)]
        bench_deck("bus deck", bus, "mm-N-t", pts, 600.0, tmp / "bus")
        plate = tmp / "plate.bdf"
        boxes = plate_deck(plate)
        pts = [InterfacePoint(f"P{k + 1}", node=g, dofs=("z",)) for k, g in enumerate(boxes)]
        bench_deck("stiffened plate", plate, "m-N-s", pts, 2000.0, tmp / "plate", directions=("z",))
    t, modes = timed(lambda: read_op2_modes(ROOT / "tests" / "data" / "nastran" / "plate_py.op2", units="in-lbf-s"))
    print(f"OP2 read (plate_py.op2, {len(modes.grids)} GRIDs, {modes.frequency_hz.size} modes): {1e3 * t:.0f} ms")


if __name__ == "__main__":
    main()
