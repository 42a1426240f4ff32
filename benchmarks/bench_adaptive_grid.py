"""Adaptive analysis grid against each shipped study's fixed grid and a fine grid (issue 15 item 3).

For every shipped study (studies/*.toml, studies/*/*.toml): the adaptive grid
(:meth:`impmob_uq.study.config_system.FrequencySettings.adaptive`: the study's defaults,
placement "auto", rms tolerance 1e-3 on the nominal and 16 pilot samples, 16 held-out check
samples; at most 2000 points) and the study's own
fixed grid, against a fine log grid (30000 points, 0.015 % steps: its error is below 1e-8):

* ``fixed``, ``adaptive``: points; ``/fixed`` and ``/1200`` the ratios to the study's grid and
  to the issue's 1200-point grid;
* ``est``: the grid's rms error estimate (largest relative rms error of a channel over the
  pilot rows, against its 12000-point reference); ``true``: the same against the fine grid;
* ``check``: the grid's own out-of-sample estimate (largest rms error of its 16 check samples);
* ``held max``, ``>est``: over held-out samples of the design (uniform draws, a third seed) the
  largest rms error and the fraction of samples whose error exceeds ``est``; ``fixed held``:
  the fixed grid's largest error over the held-out samples (the nominal for studies without
  parameters);
* ``band est``, ``band true``: the third-octave band error (relative to max(band, 1 % of the
  channel's total)) estimated and against the fine grid, pilot rows; ``fixed band``: the fixed
  grid's, same rows;
* ``pl``: the placement "auto" chose (p: peaks, l: log); ``nom``: points of the adaptive grid
  of the nominal alone (``pilot_samples = 0``); ``s``: wall time of the adaptive grid.

Studies of the other kinds have no ``[frequency]``: ``two_dof`` is the paper's Fig. 3 case
(alpha = 0.5, lambda = 2, xi = 0.05, f1 = 100 Hz) on its FRF grid (2001 log points over
Omega 0.1-10); ``metop_panel_fe`` is the panel carrier of its committed results
(results/metop_panel_fe/metop_panel_carrier.json) with the eight units, residual on, on the
CalculiX grid of that folder. One core, BLAS on one thread.

``--quadrature peak`` sizes the adaptive grid with the peak-corrected trapezoid rule
(:func:`impmob_uq.physics.spectral.peak_corrections`) and measures the adaptive grid's errors with
it (``est``, ``true``, ``check``, ``held max``, ``band``), always against the trapezoid rule on
the fine grid; the ``fixed`` columns stay the trapezoid rule's. ``--tolerance`` sizes the grid
with another rms tolerance than the study's (1e-3), e.g. 5e-4 for a margin on held-out samples.
With the peak rule the grid is sized on the nominal, the pilots and the 16 check samples (``check``
is then in-sample; ``held max`` stays out-of-sample), each within half the tolerance, with the
safety step of :data:`impmob_uq.physics.grid.PEAK_SAFETY_FRACTION` (``--safety`` sets it);
``--pilots`` sizes with another number of pilot samples than the study's (16).
Run:  python benchmarks/bench_adaptive_grid.py [study ...] [--held N] [--quadrature peak] [--tolerance T]
[--pilots N] [--safety S]
"""

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from impmob_uq.physics.spectral import band_mean_square, octave_bands, rms
from impmob_uq.solver import solve
from impmob_uq.study.config import load_study
from impmob_uq.study.config_system import FrequencySettings

ROOT = Path(__file__).resolve().parents[1]
STUDIES = ROOT / "studies"
ALL = ("quick", "metop_panel_uq", "metop_panel_uq_plate", "metop_panel_equipment", "bus_bdf/bus_bdf",
       "two_dof", "metop_panel_fe/metop_panel_fe", "metop_panel_acoustic")
FINE = 30000
HELD_SEED = 7
MAX_POINTS = 2000


def _solve(system, f):
    """PSDs in slices of the grid (memory of a batched solve grows with samples x frequencies)."""
    n = int(np.prod(system.carrier.natural_frequency_hz.shape[:-1]))
    step = max(64, 4096 // max(n, 1))
    return np.concatenate([solve(system, part, check_truncation=False).psd
                           for part in np.array_split(f, -(-f.size // step))], axis=-2)  # no 1-point slice


def _rows(systems, f):
    return np.concatenate([_solve(s, f).reshape((-1, f.size) + _solve(s, f[:2]).shape[-1:]) for s in systems])


def _errors(f, p, f_ref, p_ref, bands, quadrature="trapezoid"):
    """Per row: largest relative rms error and band error (relative to max(band, 1 % total)) of
    the rule ``quadrature`` on ``f`` against the trapezoid rule on the fine grid ``f_ref``."""
    e = np.max(np.abs(rms(f, p, axis=-2, quadrature=quadrature) / rms(f_ref, p_ref, axis=-2) - 1), axis=-1)
    if bands is None:
        return e, np.zeros_like(e)
    ref_b = band_mean_square(f_ref, p_ref, bands, axis=-2)
    got_b = band_mean_square(f, p, bands, axis=-2, quadrature=quadrature)
    ms = np.trapezoid(p_ref, f_ref, axis=-2)[:, None]
    return e, np.max(np.abs(got_b - ref_b) / np.maximum(ref_b, 1e-2 * ms), axis=(1, 2))


def _other_kind(name, quadrature="trapezoid"):
    """(system, fixed grid, FrequencySettings) of the two_dof and metop_panel_fe studies."""
    from impmob_uq.io.carrier_file import read_carrier
    from impmob_uq.model import Carrier, CoupledSystem, EquipmentUnit, Excitation
    from impmob_uq.spectra import FlatSpectrum

    if name == "two_dof":
        st = load_study(STUDIES / "two_dof.toml")
        fc = st.settings.frf_case
        m1, f1 = 10.0, 100.0
        xi1, xi2 = st.settings.damping1, st.settings.damping2
        m2, f2 = fc.mass_ratio * m1, fc.frequency_ratio * f1
        k1 = m1 * (2 * np.pi * f1) ** 2
        car = Carrier(natural_frequency_hz=[f1], damping=[xi1], mode_shapes=[[1 / np.sqrt(m1)]],
                      participation=[[np.sqrt(m1)]], rigid_shapes=[[1.0]], mass_kg=m1, static_compliance=[[1 / k1]],
                      dof_labels=["p"])
        system = CoupledSystem(car, [EquipmentUnit.from_modes("L", "p", [(f2, m2, xi2)])],
                               Excitation.base(FlatSpectrum()), use_residual=True)
        fixed = f1 * np.geomspace(fc.omega_min, fc.omega_max, fc.omega_count)
        return system, fixed, FrequencySettings(float(fixed[0]), float(fixed[-1]), MAX_POINTS, "adaptive",
                                                pilot_samples=0, quadrature=quadrature)
    st = load_study(STUDIES / f"{name}.toml")
    folder = ROOT / "results" / "metop_panel_fe"
    carrier, _ = read_carrier(folder / "metop_panel_carrier.json")
    system = CoupledSystem(carrier, list(st.units), Excitation.base(FlatSpectrum(), "z"), use_residual=True)
    fixed = pd.read_csv(folder / "calculix_coupled_frf.csv")["f_hz"].to_numpy(dtype=float)
    an = st.analysis
    return system, fixed, FrequencySettings(an.f_min_hz, an.f_max_hz, MAX_POINTS, "adaptive", pilot_samples=0,
                                            quadrature=quadrature)


def study_row(name, n_held=32, fine_points=FINE, quadrature="trapezoid", tolerance=None, pilots=None):
    """One row of the table (a dict); the adaptive grid is sized with ``quadrature`` and its
    errors are those of that rule (the fixed grid's: the trapezoid rule's)."""
    if name in ("two_dof", "metop_panel_fe/metop_panel_fe"):
        system, fixed, fr = _other_kind(name, quadrature)
        space = targets = None
    else:
        st = load_study(STUDIES / f"{name}.toml")
        system, fixed = st.system, np.asarray(st.f_hz)
        space, targets = st.space, st.parameter_targets
        fr = replace(st.frequency, spacing="adaptive", points=MAX_POINTS, quadrature=quadrature)
    fr = fr if tolerance is None else replace(fr, tolerance=tolerance)
    fr = fr if pilots is None or space is None else replace(fr, pilot_samples=pilots)
    t = time.perf_counter()
    g = fr.adaptive(system, space, targets)
    seconds = time.perf_counter() - t
    n_nom = replace(fr, pilot_samples=0, check_samples=0).adaptive(system, space, targets).f_hz.size
    pilot = fr.pilot(system, space, targets)
    held = None
    if space is not None and n_held:
        from impmob_uq.uq.apply import apply_samples

        unit = np.random.default_rng(HELD_SEED).random((n_held, space.dimension))
        held = apply_samples(system, st.bindings(), space.transform(unit))[0]
    bands = octave_bands(fr.min_hz, fr.max_hz, 3)
    fine = np.geomspace(fr.min_hz, fr.max_hz, fine_points)
    rows = [system] + ([] if pilot is None else [pilot])
    p_fine = _rows(rows, fine)
    e, b = _errors(g.f_hz, _rows(rows, g.f_hz), fine, p_fine, bands, quadrature)
    # the fixed grid may not span the adaptive range exactly (CalculiX's grid): its own fine grid
    fine_x = np.geomspace(fixed[0], fixed[-1], fine_points)
    bands_x = octave_bands(fixed[0], fixed[-1], 3)
    ex, bx = _errors(fixed, _rows(rows, fixed), fine_x, _rows(rows, fine_x), bands_x)
    out = {"study": name, "fixed": int(fixed.size), "adaptive": int(g.f_hz.size),
           "per_fixed": g.f_hz.size / fixed.size, "per_1200": g.f_hz.size / 1200, "est": g.rms_error,
           "true": float(e.max()), "held_max": np.nan, "over_est": np.nan, "fixed_held": float(ex.max()),
           "band_est": g.band_error, "band_true": float(b.max()), "fixed_band": float(bx.max()),
           "nominal_only": n_nom, "placement": g.placement, "check": g.check_rms_error, "seconds": seconds,
           "pilot_rows": g.n_rows}
    if held is not None:
        ph = _solve(held, fine)
        eh, _ = _errors(g.f_hz, _solve(held, g.f_hz), fine, ph, None, quadrature)
        exh, _ = _errors(fixed, _solve(held, fixed), fine, ph, None)
        out.update(held_max=float(eh.max()), over_est=float(np.mean(eh > g.rms_error)), fixed_held=float(exh.max()),
                   held_p95=float(np.quantile(eh, 0.95)))
    return out


def main(names=ALL, n_held=32, quadrature="trapezoid", tolerance=None, pilots=None):
    head = (f"{'study':<32} {'fixed':>5} {'adapt':>5} {'/fixed':>6} {'/1200':>5} {'est':>7} {'true':>7} "
            f"{'check':>7} {'held max':>8} {'>est':>5} {'fixed held':>10} {'band est':>8} {'band true':>9} "
            f"{'fixed band':>10} {'pl':>2} {'nom':>4} {'s':>6}")
    print(head, flush=True)
    rows = []
    for name in names:
        acoustic = "acoustic" in name  # ~3 ms per frequency: fewer held-out samples, a coarser fine grid
        r = study_row(name, n_held=min(n_held, 4) if acoustic else n_held, fine_points=16000 if acoustic else FINE,
                      quadrature=quadrature, tolerance=tolerance, pilots=pilots)
        rows.append(r)
        print(f"{r['study']:<32} {r['fixed']:5d} {r['adaptive']:5d} {r['per_fixed']:6.2f} {r['per_1200']:5.2f} "
              f"{r['est']:7.1e} {r['true']:7.1e} {r['check']:7.1e} {r['held_max']:8.1e} {r['over_est']:5.2f} "
              f"{r['fixed_held']:10.1e} {r['band_est']:8.1e} {r['band_true']:9.1e} {r['fixed_band']:10.1e} "
              f"{r['placement'][0]:>2} {r['nominal_only']:4d} {r['seconds']:6.1f}",
              flush=True)
    return rows


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("studies", nargs="*", default=list(ALL))
    ap.add_argument("--held", type=int, default=32, help="held-out samples per study (default 32)")
    ap.add_argument("--quadrature", choices=("trapezoid", "peak"), default="trapezoid",
                    help="rule the adaptive grid is sized with and measured by (default trapezoid)")
    ap.add_argument("--tolerance", type=float, default=None,
                    help="rms tolerance the adaptive grid is sized with (default the study's, 1e-3)")
    ap.add_argument("--log-floor", type=int, default=None,
                    help="with --quadrature peak: points of the log floor of placement peaks "
                         "(default impmob_uq.physics.grid.PEAK_LOG_FLOOR_POINTS)")
    ap.add_argument("--safety", type=float, default=None,
                    help="with --quadrature peak: n passes only if n + max(2, safety n) does "
                         "(default impmob_uq.physics.grid.PEAK_SAFETY_FRACTION)")
    ap.add_argument("--pilots", type=int, default=None,
                    help="pilot samples the adaptive grid is sized with (default the study's, 16)")
    a = ap.parse_args()
    from impmob_uq.physics import grid

    if a.log_floor is not None:
        grid.PEAK_LOG_FLOOR_POINTS = a.log_floor
    if a.safety is not None:
        grid.PEAK_SAFETY_FRACTION = a.safety
    main(tuple(a.studies), a.held, a.quadrature, a.tolerance, a.pilots)
