"""Levels stage of the study runner: Monte Carlo statistics -> test levels, per unit.

For each unit (its first interface DOF): acceptance = envelope of the maximum expected level
(the study's statistic, P95/50 by default) of the coupled interface acceleration PSD,
qualification = acceptance + margin (NASA-STD-7001A); the force-limit spec from the interface
force PSD; the blanket-factor practice (bare-carrier envelope x factor, GEVS) with margins and
exceedance probabilities; and force limits (C^2, two-DOF, notched input). Files under
``levels/``; see ``docs/results_folder.md``. Pure: :func:`compute_levels` returns tables and
specs keyed by the file they become; :mod:`impmob_uq.io.results` writes them.
"""

from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from threadpoolctl import threadpool_limits

from ..equipment.measured import MeasuredUnit
from ..errors import InputError
from ..levels.envelope import EnvelopeOptions, max_hold_smooth
from ..levels.excess import envelope_excess, notched_breakpoint_table, trade_table
from ..levels.force_limit_specs import derive_force_limits, primary_mode
from ..levels.load_factors import (
    LOAD_FACTOR_QUANTITIES,
    load_factor_samples,
    mass_acceleration_curve,
    miles_load_factor,
)
from ..levels.margins import derive_margins
from ..levels.qualification import derive_levels, statistic_psd
from ..levels.spec import BreakpointSpec
from ..stats.percentiles import SmallSampleWarning
from ..units import G0


def _safe(name: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in name)


@dataclass(frozen=True)
class LevelsResult:
    """The levels of every unit.

    tables : ``"levels/margins"``, ``"levels/force_limit_spectra_<unit>"``, ``"exceedance"``, ...
    specs : ``"levels/<unit>_acceptance"`` -> ``(BreakpointSpec, note)``
    summary : one row per unit (MPE, acceptance, qualification, blanket grms, overtest, force limits)
    messages : the under-cover warnings (``levels/UNDER-COVERS.txt``)
    """

    tables: dict = field(default_factory=dict)
    specs: dict = field(default_factory=dict)
    summary: pd.DataFrame | None = None
    messages: tuple = ()


def level_channels(unit, direction: str | None = None):
    """The channels a unit's levels are derived from: ``(dof, accel, force, free_accel)`` keys
    of :meth:`~impmob_uq.solver.Channels.index`.

    * a unit on one point: its interface DOF along the base-input ``direction`` when it has one
      (a 3- or 6-DOF unit under a load case), else its first interface DOF (a one-DOF unit);
    * a unit on several feet (rigid base, ``attachment``): its reference point, the base motion a
      shaker test imposes on the unit, along the base-input ``direction`` when the unit has that
      translation (else its first reference translation); the bare-carrier channel is the first
      foot DOF along the same axis (the carrier at the unit's footprint without the unit).
    """
    if unit.attachment is None:
        dofs = unit.interface_dofs
        dof = next((d for d in dofs if len(dofs) > 1 and d.rsplit(".", 1)[-1] == direction), dofs[0])
        return (dof, *({"unit": unit.name, "quantity": q, "dof": dof} for q in ("accel", "force", "free_accel")))
    refs = list(unit.reference_dofs)
    trans = [d for d in refs if d.rsplit(".", 1)[-1] in ("x", "y", "z")] or refs
    dof = next((d for d in trans if d.rsplit(".", 1)[-1] == direction), trans[0])
    axis = dof.rsplit(".", 1)[-1]
    foot = next((d for d in unit.interface_dofs if d.rsplit(".", 1)[-1] == axis), unit.interface_dofs[0])
    return (dof, {"unit": unit.name, "quantity": "ref_accel", "dof": dof},
            {"unit": unit.name, "quantity": "ref_force", "dof": dof},
            {"unit": unit.name, "quantity": "free_accel", "dof": foot})


def _unit_levels(f, acc, frc, free, modal, nominal, lv_kw, mt_kw):
    """The envelopes of one unit: its levels (Eqs. of levels/qualification) and margins against
    the blanket practice (levels/margins); the costly part of the stage, run per unit.

    BLAS runs on one thread here, a safeguard: the envelope's linear programs and SLSQP steps
    round the same sums differently with a multi-threaded BLAS. The envelope itself no longer
    follows round-off (:func:`~impmob_uq.levels.envelope.envelope_spec` searches on the inputs
    rounded to ``input_bits`` and keeps lattice or grid points chosen with a tie far above
    round-off): with 2 threads 0 of bus_bdf's 72 envelopes changed (15 before that rule)."""
    with threadpool_limits(1), warnings.catch_warnings():
        warnings.simplefilter("ignore", SmallSampleWarning)
        lv = derive_levels(f, acc, nominal_accel_psd=nominal["accel"], samples_force_psd=frc,
                           nominal_force_psd=nominal["force"], samples_modal_psd=modal, **lv_kw)
        mt = derive_margins(f, acc, lv, nominal_free_psd=nominal["free"], samples_free_psd=free, **mt_kw)
    return lv, mt


def _map_units(jobs, n_jobs: int, alongside=None):
    """``_unit_levels`` over the units, in order, and ``alongside()``: (derived, its value).

    With ``n_jobs`` > 1 the units run in that many worker processes (the same numbers: each
    unit's envelopes are a pure function of its inputs) and ``alongside`` meanwhile in a daemon
    thread of this process, which only waited for the workers before. The workers are handed
    the units from this thread, so Ctrl-C stops them as it did (joblib cancels its tasks), and
    the thread, pure computation, ends with the process. Else one after the other."""
    if not (n_jobs > 1 and len(jobs) > 1):
        derived = [_unit_levels(*j) for j in jobs]
        return derived, (alongside() if alongside is not None else None)
    from joblib import Parallel, delayed

    out: dict = {}

    def target():
        try:
            out["value"] = alongside()
        except BaseException as exc:  # noqa: BLE001 - re-raised in the caller's thread
            out["error"] = exc

    side = None
    if alongside is not None:
        side = threading.Thread(target=target, name="impmob-alongside-levels", daemon=True)
        side.start()
    derived = Parallel(n_jobs=min(n_jobs, len(jobs)), backend="loky")(delayed(_unit_levels)(*j) for j in jobs)
    if side is not None:
        side.join()
        if "error" in out:
            raise out["error"]
    return derived, out.get("value")


def compute_levels(study, mc_run, nominal, n_jobs: int = 1, *, alongside=None):
    """Derive the levels of every unit from the Monte Carlo run (none without its PSDs).

    ``n_jobs`` > 1 derives the units' envelopes in that many worker processes (same numbers).
    ``alongside``: a callable of no arguments, run while the workers derive the envelopes (the
    study's summaries, which do not depend on the levels; in a thread when ``n_jobs`` > 1); with
    it the function returns ``(LevelsResult, alongside())``, else the LevelsResult."""
    if mc_run is None or mc_run.psd is None:
        return LevelsResult() if alongside is None else (LevelsResult(), alongside())
    s = study.levels
    f = np.asarray(mc_run.f_hz)
    ok = ~mc_run.failed
    psd_column = {int(c): j for j, c in enumerate(mc_run.psd_channels)}  # channel -> column of mc_run.psd
    car = study.system.carrier
    env = dict(envelope=EnvelopeOptions(max_breakpoints=s.max_breakpoints, min_slope_db_oct=s.min_slope_db_oct,
                                        max_slope_db_oct=s.max_slope_db_oct, smoothing_octave=s.smoothing_octave))

    def _find(channels, key):
        hit = channels.indices(**key)
        return int(hit[0]) if hit.size else None

    def samples(**key):
        """Sampled PSDs of one channel (unit, quantity, dof or mode), None when not kept."""
        c = _find(mc_run.channels, key)
        j = psd_column.get(c)
        return None if j is None else mc_run.psd[ok, :, j].astype(float)

    def nom(**key):
        c = _find(nominal.channels, key)
        return None if c is None else nominal.psd[:, c]

    options = env["envelope"]
    keys, jobs = [], []
    direction = next((src.location for src in study.system.excitation.sources if src.kind == "base"), None)
    for u in study.system.units:
        dof, acc, frc, free = level_channels(u, direction)
        modal = ({m: samples(unit=u.name, quantity="modal", mode=m) for m in u.mode_labels}
                 if s.modal and u.n_modes else None)
        if modal is not None and any(v is None for v in modal.values()):
            modal = None
        lv_kw = dict(unit_name=u.name, statistic=s.statistic, method=s.statistic_method, margin_db=s.margin_db,
                     **env)
        mt_kw = dict(blanket_factor_db=s.blanket_factor_db, generic_spec=s.generic_spec, beta=s.beta,
                     confidence=study.outputs.exceedance_confidence, **env)
        keys.append((dof, acc, frc, free))
        jobs.append((f, samples(**acc), samples(**frc), samples(**free), modal,
                     {"accel": nom(**acc), "force": nom(**frc), "free": nom(**free)}, lv_kw, mt_kw))
    derived, value = _map_units(jobs, n_jobs, alongside)
    with threadpool_limits(1):  # the rest of the stage as reproducible as the envelopes (see _unit_levels)
        levels = _assemble(study, f, s, car, options, nominal, samples, nom, keys, derived)
    return levels if alongside is None else (levels, value)


def _assemble(study, f, s, car, options, nominal, samples, nom, keys, derived) -> LevelsResult:
    """Tables and specs of the levels stage from each unit's derived levels and margins."""
    specs, tables = {}, {}
    summary, margins, bands, forces, tables_bp, exceed, messages = [], [], [], [], [], [], []
    excess, load_factors = [], []
    for u, (dof, acc, frc, free), (lv, mt) in zip(study.system.units, keys, derived):
        acc_name = nominal.channels.names[nominal.channels.index(**acc)]
        stem = "levels/" + _safe(u.name)
        a = lv.acceleration
        specs[f"{stem}_acceptance"] = (a.acceptance, f"{u.name} acceptance = envelope of {a.statistic_label}")
        specs[f"{stem}_qualification"] = (a.qualification,
                                          f"{u.name} qualification = acceptance + {s.margin_db:g} dB")
        if lv.force is not None:
            specs[f"{stem}_force_limit"] = (lv.force.qualification,
                                            f"{u.name} force limit (qualification) = envelope of "
                                            f"{lv.force.statistic_label} + {s.margin_db:g} dB")
        for name, spec in mt.comparison_specs.items():
            if name.startswith("blanket"):
                db = name.split("+")[-1].replace(" dB", "").strip()
                specs[f"{stem}_blanket_{db}dB"] = (spec, f"{u.name} {name}: {mt.bare_carrier.label}")
        tables_bp.append(lv.breakpoint_tables())
        m = mt.specs.copy()
        if "unit" not in m:
            m.insert(0, "unit", u.name)
        margins.append(m)
        b = mt.bands.copy()
        if "unit" not in b:
            b.insert(0, "unit", u.name)
        bands.append(b)
        messages.extend(mt.messages)
        for _, row in mt.specs.iterrows():
            exceed.append({"channel": acc_name, "level_name": row["spec"], "level": row["grms_g"],
                           "probability": row.get("p_exceed_rms"), "ci_lower": row.get("p_exceed_rms_lower"),
                           "ci_upper": row.get("p_exceed_rms_upper"), "confidence": row.get("confidence"),
                           "what": "P(sample grms > spec grms)"})
        row = {"unit": u.name, "statistic": a.statistic_label, "mpe_grms": a.mpe_rms,
               "acceptance_grms": a.acceptance_rms, "qualification_grms": a.qualification_rms}
        blankets = mt.specs[mt.specs["kind"] == "blanket"] if "kind" in mt.specs else mt.specs.iloc[0:0]
        if len(blankets):
            first = blankets.iloc[0]
            row["blanket_spec"] = first["spec"]
            row["blanket_grms"] = first["grms_g"]
            row["overtest_db"] = 20 * np.log10(first["grms_g"] / a.qualification_rms)
        row["undercovers"] = bool(mt.undercovers)
        if s.force_limits and lv.force is not None and (u.attachment is not None or not u.n_modes):
            forces.append({"unit": u.name, "error": "force limits not derived: the two-DOF method needs a unit "
                           "with modes on one interface point (this unit is " + (
                               "on several feet)" if u.attachment is not None
                               else "measured, without modes)" if isinstance(u, MeasuredUnit)
                               else "rigid, without modes)")})
        elif s.force_limits and lv.force is not None:
            try:
                fl = derive_force_limits(f, lv, u, basis="qualification",
                                         carrier_frequency_hz=np.asarray(car.natural_frequency_hz),
                                         carrier_mode_shape=np.asarray(car.mode_shapes[:, car.dof_index(dof)]),
                                         dof_index=u.interface_dofs.index(dof))
            except Exception as exc:  # noqa: BLE001 - a force-limit failure must not lose the study
                forces.append({"unit": u.name, "error": str(exc)})
            else:
                fs = fl.summary_frame() if hasattr(fl, "summary_frame") else pd.DataFrame([fl.summary])
                if "unit" not in fs:
                    fs.insert(0, "unit", u.name)
                forces.append(fs.iloc[0].to_dict())
                tables[f"levels/force_limit_spectra_{_safe(u.name)}"] = fl.spectra
                row["force_limit_rms_n"] = fl.summary.get("force_limit_rms_n")
                row["c2_at_f0"] = fl.summary.get("c2_at_f0")
                row["max_notch_db"] = fl.summary.get("max_notch_depth_db")
                if "notched_accel_g2_hz" in fl.spectra:
                    sp = fl.spectra
                    notched = notched_breakpoint_table(fl.acceleration_spec, sp["frequency_hz"].to_numpy(float),
                                                       sp["notched_accel_g2_hz"].to_numpy(float))
                    tables[f"{stem}_qualification_notched"] = notched
                    excess.append(_excess_row(u.name, "acceleration", "qualification notched", f, a.mpe_psd,
                                              BreakpointSpec(notched["frequency_hz"], notched["asd"]), a.statistic,
                                              notched.attrs["max_notch_depth_db"]))
        for label, spec in [("acceptance", a.acceptance), ("qualification", a.qualification),
                            *mt.comparison_specs.items()]:
            if label != "statistical qualification":
                excess.append(_excess_row(u.name, "acceleration", label, f, a.mpe_psd, spec, a.statistic))
        if lv.force is not None:
            for label, spec in (("force limit acceptance", lv.force.acceptance),
                                ("force limit qualification", lv.force.qualification)):
                excess.append(_excess_row(u.name, "force", label, f, lv.force.mpe_psd, spec, lv.force.statistic))
        tables[f"levels/statistic_{_safe(u.name)}"] = _statistic_frame(f, lv, options, nom(**acc))
        if s.trade_table:
            tr = trade_table(f, a.mpe_psd, options, breakpoints=s.trade_breakpoints,
                             slopes_db_oct=s.trade_slopes_db_oct, n_jobs=study.run.n_jobs)
            tr.insert(0, "unit", u.name)
            tables[f"levels/trade_{_safe(u.name)}"] = tr
        if s.load_factors and u.n_modes:
            load_factors.extend(_load_factor_rows(study, u, f, samples, nom, mt))
        summary.append(row)
    if excess:
        tables["levels/excess"] = pd.DataFrame(excess)
    if load_factors:
        tables["levels/load_factors"] = pd.DataFrame(load_factors)
    tables["levels/margins"] = pd.concat(margins, ignore_index=True)
    tables["levels/margins_bands"] = pd.concat(bands, ignore_index=True)
    tables["levels/breakpoints"] = pd.concat(tables_bp, ignore_index=True)
    if forces:
        tables["levels/force_limits"] = pd.DataFrame(forces)
    tables["exceedance"] = pd.DataFrame(exceed)
    return LevelsResult(tables=tables, specs=specs, summary=pd.DataFrame(summary), messages=tuple(messages))


def _excess_row(unit, quantity, spec_name, f, statistic, spec, statistic_name, notch_db=np.nan):
    e = envelope_excess(f, statistic, spec)
    return {"unit": unit, "quantity": quantity, "spec": spec_name, "statistic": statistic_name,
            "n_breakpoints": int(spec.frequency_hz.size), "statistic_rms": e["statistic_rms"],
            "spec_rms": e["spec_rms"], "excess_rms_db": e["excess_rms_db"], "max_excess_db": e["max_excess_db"],
            "max_excess_hz": e["max_excess_hz"], "min_excess_db": e["min_excess_db"],
            "max_notch_depth_db": notch_db}


def _statistic_frame(f, lv, options, nominal):
    """The statistic every spec is built from, at full resolution, with what was enveloped."""
    a = lv.acceleration
    target = a.mpe_psd if options.smoothing_octave is None else max_hold_smooth(f, a.mpe_psd, options.smoothing_octave)
    out = {"frequency_hz": f, "statistic_g2_hz": a.mpe_psd, "enveloped_g2_hz": target,
           "acceptance_g2_hz": a.acceptance.asd_at(f), "qualification_g2_hz": a.qualification.asd_at(f)}
    if nominal is not None:
        out["nominal_g2_hz"] = np.asarray(nominal, dtype=float)
    if lv.force is not None:
        out["force_statistic_n2_hz"] = lv.force.mpe_psd
        out["force_limit_acceptance_n2_hz"] = lv.force.acceptance.asd_at(f)
    frame = pd.DataFrame(out)
    frame.attrs["statistic"] = a.statistic_label
    return frame


def _load_factor_rows(study, u, f, samples, nom, mt):
    """Rows of ``levels/load_factors.csv`` for every interface axis of one unit."""
    s = study.levels
    rows = []
    blanket = next((spec for name, spec in mt.comparison_specs.items() if name.startswith("blanket")), None)
    qa, qf = ("accel", "force") if u.attachment is None else ("ref_accel", "ref_force")
    for i, dof in enumerate(u.interface_dofs if u.attachment is None else u.reference_dofs):
        acc = samples(unit=u.name, quantity=qa, dof=dof)
        if acc is None:
            continue
        frc = samples(unit=u.name, quantity=qf, dof=dof)
        pm = primary_mode(u, i)
        q = 0.5 / pm.damping_ratio if pm.damping_ratio > 0 else float("inf")
        lf = dict(total_mass_kg=pm.total_mass_kg, f0_hz=pm.frequency_hz, q=q)
        per_sample = load_factor_samples(f, acc, frc, **lf)
        na, nf = nom(unit=u.name, quantity=qa, dof=dof), nom(unit=u.name, quantity=qf, dof=dof)
        nominal = (load_factor_samples(f, na[None, :], None if nf is None else nf[None, :], **lf)
                   if na is not None else {k: [np.nan] for k in LOAD_FACTOR_QUANTITIES})
        mac = (mass_acceleration_curve(pm.total_mass_kg, s.mass_acceleration_curve)
               if s.mass_acceleration_curve else np.nan)
        blanket_lf = np.nan
        if blanket is not None and i == 0 and blanket.frequency_hz[0] <= pm.frequency_hz <= blanket.frequency_hz[-1]:
            blanket_lf = float(miles_load_factor(pm.frequency_hz, q, blanket.asd_at(pm.frequency_hz)))
        for quantity, unit in LOAD_FACTOR_QUANTITIES.items():
            v = per_sample[quantity]
            row = {"unit": u.name, "dof": dof, "quantity": quantity, "rms_unit": unit, "n_sigma": 3.0,
                   "total_mass_kg": pm.total_mass_kg, "primary_frequency_hz": pm.frequency_hz, "q": q,
                   "nominal": float(nominal[quantity][0])}
            ok = np.isfinite(v) & (v > 0)
            if ok.sum() >= 2:
                row.update(mean=float(v[ok].mean()), p50=float(np.percentile(v[ok], 50)),
                           p95=float(np.percentile(v[ok], 95)))
                try:
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore", SmallSampleWarning)
                        value, label = statistic_psd(v[ok, None] ** 2, s.statistic, method=s.statistic_method,
                                                     quantity=f"squared {quantity}")
                except InputError as exc:  # e.g. too few samples for a distribution-free bound
                    value, label = [np.nan], str(exc)
                row.update(statistic=s.statistic, statistic_label=label, statistic_value=float(np.sqrt(value[0])))
            scale = 1.0 if unit == "g" else pm.total_mass_kg * G0  # force rows: the blanket/curve times M0 g0
            row["blanket_miles"] = blanket_lf * scale if quantity != "interface_accel_g" else np.nan
            row["mass_acceleration_curve"] = mac * scale if quantity != "interface_accel_g" else np.nan
            rows.append(row)
    return rows
