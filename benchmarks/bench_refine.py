"""Per-sample refinement of the rms against a fine grid, on every shipped study (issue 15 item 3).

For every shipped study: a common log grid of ``common`` points over the study's band (the PSDs of
a run, the percentiles) and E points per sample of its own (:mod:`impmob_uq.physics.refine`,
``[frequency] refine_points = E``), the rms by the peak rule (``--quadrature``) on the union,
against the trapezoid rule on a fine log grid (30000 points; 16000 for the acoustic study) of the
same band. Points count as ``common + E`` (``total``, ``/1200``: the ratio to the issue's
1200-point grid). Columns:

* ``held max``, ``held p95``: largest and 95th-percentile rms error (largest over channels) of
  held-out samples of the design (uniform draws, seed 7, as bench_adaptive_grid.py), used for
  nothing else (the refinement has no sizing step: every sample is held out);
* ``common only``: the same common grid without the refinement (largest error);
* ``nominal``: the nominal system's error with the refinement;
* ``us/pt``: the refinement's solve (per-sample frequencies: the compiled kernel where the common
  grid's is, else numpy or the acoustic path) per sample and own point,
  against ``us/pt c``, the common grid's (compiled kernel when numba is installed).

``two_dof`` and ``metop_panel_fe`` have no parameters (nominal only). The acoustic study's
fine grid has 16000 points (as bench_adaptive_grid.py: its field costs about 0.1-0.3 ms per
sample and frequency); its own points are solved by the acoustic path on per-sample frequencies.
With metop_panel_uq, a last line gives the wall time per sample of the refined rms against the
1200-point trapezoid in the same run (:func:`cost_row`). With metop_panel_equipment, rows on its
measured unit follow (:func:`measured_rows`): the
refinement with the noise-free model on the same lines, and the 1 % noise's own scatter.
Run:  python benchmarks/bench_refine.py [study ...] [--common 250] [--points 150] [--held 64]
[--quadrature peak]
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_adaptive_grid import ALL, HELD_SEED, STUDIES, _other_kind, _solve

from impmob_uq.physics.refine import refine
from impmob_uq.physics.spectral import mean_square
from impmob_uq.solver import solve
from impmob_uq.study.config import load_study

FINE = 30000
FINE_ACOUSTIC = 16000


def _batch(p):
    return p if p.ndim == 3 else p[None]


def study_rows(name, commons=(250,), points=(150,), n_held=64, quadrature="peak"):
    """Rows (dicts) of the table for one study: one per (common, E)."""
    if name in ("two_dof", "metop_panel_fe/metop_panel_fe"):
        system, _, fr = _other_kind(name)
        held = None
        lo, hi = fr.min_hz, fr.max_hz
    else:
        st = load_study(STUDIES / f"{name}.toml")
        system, space = st.system, st.space
        lo, hi = st.frequency.min_hz, st.frequency.max_hz
        held = None
        if space is not None and n_held:
            from impmob_uq.uq.apply import apply_samples

            unit = np.random.default_rng(HELD_SEED).random((n_held, space.dimension))
            held = apply_samples(system, st.bindings(), space.transform(unit))[0]
    fine = np.geomspace(lo, hi, FINE_ACOUSTIC if "acoustic" in name else FINE)
    cases = [("nominal", system)] + ([] if held is None else [("held", held)])
    ref = {k: np.trapezoid(_batch(_solve(s, fine)), fine, axis=-2) for k, s in cases}
    rows = []
    for n in commons:
        f = np.geomspace(lo, hi, n)
        for e in points:
            out = {"study": name, "common": n, "E": e, "total": n + e}
            for k, s in cases:
                t = time.perf_counter()
                p = _batch(solve(s, f, check_truncation=False).psd)
                tc = time.perf_counter() - t
                times = []

                def psd_of(fe, s=s, times=times):
                    t0 = time.perf_counter()
                    q = solve(s, fe, check_truncation=False).psd
                    times.append(time.perf_counter() - t0)
                    return _batch(q)

                ms = refine(f, p, psd_of, e, quadrature=quadrature)[0]
                err = np.max(np.abs(np.sqrt(ms / ref[k]) - 1), axis=-1)
                err0 = np.max(np.abs(np.sqrt(mean_square(f, p, axis=-2, quadrature=quadrature) / ref[k]) - 1), axis=-1)
                out[f"{k}_max"] = float(err.max())
                out[f"{k}_p95"] = float(np.quantile(err, 0.95))
                out[f"{k}_common"] = float(err0.max())
                if k == cases[-1][0]:
                    out["us_pt"] = 1e6 * sum(times) / (p.shape[0] * e)
                    out["us_pt_common"] = 1e6 * tc / (p.shape[0] * n)
            rows.append(out)
    return rows


def measured_rows(commons=(250,), points=(150,), n_held=64, quadrature="peak"):
    """metop_panel_equipment's SSPA-A is measured (synthetic: its Table 2 model with 1 % complex
    noise per line, studies/equipment/make_sspa_base_drive.py). Against the same fine grid, rows of
    the refinement with the unit's data replaced by the noise-free model on the same 2400 lines,
    and the data's own scatter: the fine-grid rms of the shipped data and of two other 1 % noise
    draws against the noise-free data's, and the issue's 1200-point log trapezoid on the shipped
    data against its fine grid."""
    import dataclasses

    from bench_adaptive_grid import HELD_SEED
    from impmob_uq.physics.impedance import apparent_mass
    from impmob_uq.uq.apply import apply_samples

    sys.path.insert(0, str(STUDIES / "equipment"))
    import make_sspa_base_drive as gen

    st = load_study(STUDIES / "metop_panel_equipment.toml")
    unit = np.random.default_rng(HELD_SEED).random((n_held, st.space.dimension))
    clean = apparent_mass(2 * np.pi * gen.F_HZ, np.array([gen.FN_HZ]), np.array([0.5 / gen.Q]),
                          np.sqrt([[gen.M_EFF_KG]]), np.array([[gen.TOTAL_KG - gen.M_EFF_KG]]))
    measured = next(u for u in st.system.units if not hasattr(u, "natural_frequency_hz"))

    def held_with(mass):
        units = tuple(dataclasses.replace(u, apparent_mass=mass) if u is measured else u for u in st.system.units)
        return apply_samples(dataclasses.replace(st.system, units=units), st.bindings(), st.space.transform(unit))[0]

    lo, hi = st.frequency.min_hz, st.frequency.max_hz
    fine = np.geomspace(lo, hi, FINE)
    data = {"shipped data": measured.apparent_mass, "noise-free": clean}
    for seed in (1, 2):
        rng = np.random.default_rng(seed)
        data[f"noise seed {seed}"] = clean * (1 + 0.01 * (rng.normal(size=clean.shape)
                                                          + 1j * rng.normal(size=clean.shape)) / np.sqrt(2))
    held = {k: held_with(m) for k, m in data.items()}
    ref = {k: np.trapezoid(_batch(_solve(h, fine)), fine, axis=-2) for k, h in held.items()}
    out = []
    for n in commons:
        f = np.geomspace(lo, hi, n)
        for e in points:
            h = held["noise-free"]
            p = _batch(solve(h, f, check_truncation=False).psd)
            ms = refine(f, p, lambda fe: _batch(solve(h, fe, check_truncation=False).psd), e, quadrature=quadrature)[0]
            err = np.max(np.abs(np.sqrt(ms / ref["noise-free"]) - 1), axis=-1)
            out.append((f"noise-free SSPA-A, {n} + {e}: refined vs its fine grid", err))
    f = np.geomspace(lo, hi, 1200)
    ms = np.trapezoid(_batch(solve(held["shipped data"], f, check_truncation=False).psd), f, axis=-2)
    out.append(("shipped data, 1200-point log trapezoid vs its fine grid",
                np.max(np.abs(np.sqrt(ms / ref["shipped data"]) - 1), axis=-1)))
    for k in ("shipped data", "noise seed 1", "noise seed 2"):
        out.append((f"{k}: fine-grid rms vs the noise-free data's", np.max(np.abs(np.sqrt(ref[k] / ref["noise-free"]) - 1),
                                                                            axis=-1)))
    return out


def cost_row(name="metop_panel_uq", common=250, points=150, n_held=64, quadrature="peak", repeat=5):
    """Wall time per held-out sample of the refined rms (common grid, own points, indicator, union
    rule) against the trapezoid rule on the issue's 1200-point log grid, best of ``repeat``
    alternating runs in the same process: (ms plain, ms refined)."""
    from bench_adaptive_grid import HELD_SEED
    from impmob_uq.uq.apply import apply_samples

    st = load_study(STUDIES / f"{name}.toml")
    unit = np.random.default_rng(HELD_SEED).random((n_held, st.space.dimension))
    held = apply_samples(st.system, st.bindings(), st.space.transform(unit))[0]
    lo, hi = st.frequency.min_hz, st.frequency.max_hz
    f_plain, f_common = np.geomspace(lo, hi, 1200), np.geomspace(lo, hi, common)

    def plain():
        return np.trapezoid(solve(held, f_plain, check_truncation=False).psd, f_plain, axis=-2)

    def refined():
        p = solve(held, f_common, check_truncation=False).psd
        return refine(f_common, p, lambda fe: solve(held, fe, check_truncation=False).psd, points,
                      quadrature=quadrature)[0]

    plain(), refined()  # compile and warm
    tp, tr = [], []
    for _ in range(repeat):
        t0 = time.perf_counter()
        plain()
        t1 = time.perf_counter()
        refined()
        tp.append(t1 - t0)
        tr.append(time.perf_counter() - t1)
    return 1e3 * min(tp) / n_held, 1e3 * min(tr) / n_held


def main(names=ALL, commons=(250,), points=(150,), n_held=64, quadrature="peak"):
    print(f"{'study':<32} {'common':>6} {'E':>4} {'total':>5} {'/1200':>5} {'held max':>8} {'held p95':>8} "
          f"{'common only':>11} {'nominal':>8} {'us/pt':>6} {'us/pt c':>7}", flush=True)
    rows = []
    for name in names:
        for r in study_rows(name, commons, points, n_held, quadrature):
            rows.append(r)
            held = "held" if "held_max" in r else "nominal"
            print(f"{name:<32} {r['common']:6d} {r['E']:4d} {r['total']:5d} {r['total'] / 1200:5.2f} "
                  f"{r.get('held_max', np.nan):8.1e} {r.get('held_p95', np.nan):8.1e} {r[held + '_common']:11.1e} "
                  f"{r['nominal_max']:8.1e} {r['us_pt']:6.1f} {r['us_pt_common']:7.1f}", flush=True)
        if name == "metop_panel_equipment":
            print("  measured unit SSPA-A (1 % noise per line): held-out samples, largest / 95th percentile")
            for label, err in measured_rows(commons, points, n_held, quadrature):
                print(f"    {label:<62} {err.max():8.1e} {np.quantile(err, 0.95):8.1e}", flush=True)
    if "metop_panel_uq" in names:
        tp, tr = cost_row("metop_panel_uq", commons[0], points[0], n_held, quadrature)
        print(f"metop_panel_uq per sample: 1200-point trapezoid {tp:.3f} ms, {commons[0]} + {points[0]} refined "
              f"{tr:.3f} ms, ratio {tr / tp:.2f}", flush=True)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="*", default=list(ALL))
    ap.add_argument("--common", default="250", help="points of the common log grid, comma-separated (default 250)")
    ap.add_argument("--points", default="150", help="E, points per sample, comma-separated (default 150)")
    ap.add_argument("--held", type=int, default=64, help="held-out samples per study (default 64)")
    ap.add_argument("--quadrature", choices=("trapezoid", "peak"), default="peak")
    a = ap.parse_args()
    main(tuple(a.studies), tuple(int(x) for x in a.common.split(",")), tuple(int(x) for x in a.points.split(",")),
         a.held, a.quadrature)
