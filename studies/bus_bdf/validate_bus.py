"""Validation of the bus deck: impedance/mobility against a coupled CalculiX run, per base axis.

``python studies/bus_bdf/validate_bus.py`` converts ``bus.bdf`` (mm-N-t) to CalculiX without
its CONM2 boxes, builds the carrier at the eight box mounting grids (x, y, z; modes to
``3 x f_max``, static compliance, :func:`impmob_uq.fe.user_deck.build_deck_carrier`), and
compares, for a base acceleration along x, y and z, the interface acceleration of every box
predicted by impedance/mobility (:func:`impmob_uq.solver.solve`, each box a 3-DOF spring-mass
unit with the CONM2 mass) with the coupled CalculiX run of the converted deck with the same
spring-masses (the reference). It prints the table and writes ``validation.md`` beside it.

Damping, like for like: Rayleigh stiffness-proportional damping C = beta K everywhere. In
CalculiX it is ``*MODAL DAMPING, RAYLEIGH`` (0, beta) on the coupled modes, which is exactly
beta times the coupled stiffness, i.e. beta K on the carrier plus dashpots c = beta k in the
units; in impedance/mobility the carrier modes get xi_n = beta omega_n / 2, the truncated modes'
residual the same damping (damped residual, ``stiffness_damping_beta_s``), and each unit mode
xi = beta omega_u / 2.

Reference (relative formulation, as :mod:`impmob_uq.fe.reference`): ``*FREQUENCY`` for the
coupled modes, then one ``*STEADY STATE DYNAMICS`` step per axis with ``GRAV`` of 1 m/s^2
against the axis on the structure's elements and ``-m`` on every unit mass node; the absolute
interface acceleration per unit base acceleration is ``e_axis - omega^2 u``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
BUS_BDF = HERE / "bus.bdf"
AXES = ("x", "y", "z")

#: each box as a spring-mass unit: fixed-interface frequencies along x, y, z [Hz] (assumptions;
#: in order of the CONM2s in bus.bdf: OBC, PCDU, BAT, XPDR, RW, STR, GYRO, MTQ)
UNIT_FREQUENCIES_HZ = [
    (55.0, 62.0, 80.0), (90.0, 95.0, 120.0), (45.0, 50.0, 70.0), (110.0, 100.0, 140.0),
    (70.0, 75.0, 65.0), (150.0, 160.0, 130.0), (85.0, 80.0, 100.0), (120.0, 125.0, 95.0),
]
BETA_S = 6.4e-5  # Rayleigh beta [s]: xi = 2 % at 100 Hz
F_MIN_HZ, F_MAX_HZ = 5.0, 200.0


@dataclass
class BusValidation:
    table: list  # rows (unit, axis, calculix rms, impmob rms, error %)
    f_hz: np.ndarray
    carrier_modes: int
    coupled_modes: int
    carrier_s: float
    reference_s: float
    notes: list


def _units(conv):
    from impmob_uq.model import EquipmentUnit

    out = []
    for k, ((eid, grid, m, _cg, _i), fr) in enumerate(zip(conv.conm2, UNIT_FREQUENCIES_HZ)):
        name = f"B{k + 1}"
        fr = np.array(fr)
        out.append(EquipmentUnit(
            name=name, interface_dofs=tuple(f"{name}.{a}" for a in AXES), natural_frequency_hz=fr,
            damping_ratio=BETA_S * np.pi * fr, participation=math.sqrt(m) * np.eye(3),
            residual_mass=np.zeros((3, 3)), total_mass_kg=m))
    return out


def coupled_reference(conv, units, f_min_hz, f_max_hz, modes_max_hz, *, points_per_interval=10, bias=3.0,
                      nev=None, timeout_s=1800.0, keep_dir=None):
    """Coupled CalculiX run of the converted deck with the units as spring-masses: (f [Hz],
    {axis: (n_f, n_units, 3) complex absolute accelerations at the mounting grids per unit base
    acceleration}, coupled frequencies [Hz], wall time [s])."""
    from impmob_uq.fe.calculix import parse_dat, run_ccx

    lines = [conv.inp_path.read_text().rstrip("\n"), "** ---- validate_bus: units as spring-masses"]
    node = conv.first_aux_node + 100000
    eid = 900000
    hubs, masses = [], []
    for (_e, grid, _m, _cg, _i), u in zip(conv.conm2, units):
        m = float(u.total_mass_kg)
        k = m * (2 * np.pi * u.natural_frequency_hz) ** 2
        x = conv.grid_position_m(grid)
        lines += ["*NODE, NSET=NUNITS", f"{node}, {x[0]:.12g}, {x[1]:.12g}, {x[2]:.12g}",
                  f"*ELEMENT, TYPE=MASS, ELSET=EU{node}", f"{eid}, {node}", f"*MASS, ELSET=EU{node}", f"{m:.12g}"]
        eid += 1
        for c in range(3):
            lines += [f"*ELEMENT, TYPE=SPRING2, ELSET=EK{node}_{c + 1}", f"{eid}, {grid}, {node}",
                      f"*SPRING, ELSET=EK{node}_{c + 1}", f"{c + 1}, {c + 1}", f"{k[c]:.12e}"]
            eid += 1
        hubs.append(grid)
        masses.append((node, m))
        node += 1
    lines += ["*NSET, NSET=NHUBS"] + [", ".join(str(h) for h in hubs)]
    wall = 0.0
    if nev is None:  # count the coupled modes to modes_max_hz: CalculiX superposes every computed pair
        # (and ARPACK asked for far more pairs than it needs returns junk: 250 on this model)
        guess = 60
        while True:
            probe = run_ccx("\n".join(lines + ["*STEP", "*FREQUENCY", f"{guess}, 0., {modes_max_hz:.9g}",
                                               "*END STEP"]) + "\n", jobname="probe", timeout_s=timeout_s)
            wall += probe.wall_s
            n_in = parse_dat(probe.dat).frequency_hz[0].size
            if n_in < guess:
                nev = n_in
                break
            guess = int(1.5 * guess)
    lines += ["*STEP", "*FREQUENCY, STORAGE=YES", f"{int(nev)}, 0., {modes_max_hz:.9g}", "*END STEP"]
    for a, ax in enumerate(AXES):
        g = [0.0, 0.0, 0.0]
        g[a] = -1.0
        lines += ["*STEP", "*STEADY STATE DYNAMICS",
                  f"{f_min_hz:.9g}, {f_max_hz:.9g}, {int(points_per_interval)}, {bias:.9g}",
                  "*MODAL DAMPING, RAYLEIGH", f", , 0., {BETA_S:.9g}",
                  "*DLOAD, OP=NEW", f"ESTRUCT, GRAV, 1., {g[0]:g}, {g[1]:g}, {g[2]:g}",
                  "*CLOAD, OP=NEW"] + [f"{n}, {a + 1}, {-m:.12g}" for n, m in masses]
        lines += ["*NODE PRINT, NSET=NHUBS", "U", "*END STEP"]
    run = run_ccx("\n".join(lines) + "\n", jobname="coupled", timeout_s=timeout_s, keep_dir=keep_dir)
    dat = parse_dat(run.dat)
    f_all = dat.ssd_frequency_hz
    n = f_all.size // 3
    out = {}
    f = None
    for a, ax in enumerate(AXES):
        fa = f_all[a * n:(a + 1) * n]
        blocks = dat.ssd_displacements[a * n:(a + 1) * n]
        fu, first = np.unique(fa, return_index=True)
        u = np.array([[blocks[i][h] for h in hubs] for i in first])  # (n_f, n_units, 3)
        omega = 2 * np.pi * fu
        e = np.zeros(3)
        e[a] = 1.0
        out[ax] = e - omega[:, None, None] ** 2 * u
        if f is None:
            f = fu
        elif not np.array_equal(f, fu):
            raise RuntimeError("the steady-state grids of the three axes differ")
    return f, out, dat.frequency_hz[0].copy(), wall + run.wall_s


def impmob_response(carrier, units, f_hz, axis):
    """(n_f, n_units, 3) absolute interface accelerations per unit base acceleration along axis."""
    from impmob_uq.model import CoupledSystem, Excitation
    from impmob_uq.solver import solve
    from impmob_uq.spectra import FlatSpectrum

    sysm = CoupledSystem(carrier, units, Excitation.base(FlatSpectrum(), axis), use_residual=True,
                         damped_residual=True)
    out = solve(sysm, f_hz, keep_transfer=True, check_truncation=False, include_free=False, include_modal=False)
    idx = [[carrier.dof_index(f"{u.name}.{a}") for a in AXES] for u in units]
    return out.h_accel[:, :, 0][:, np.array(idx)]


def build_carrier(conv, modes_max_hz, workdir=None):
    from impmob_uq.fe.user_deck import InterfacePoint, build_deck_carrier

    pts = [InterfacePoint(f"B{k + 1}", node=grid, dofs=AXES) for k, (_e, grid, *_r) in enumerate(conv.conm2)]
    carrier, report = build_deck_carrier(conv.inp_path, pts, modes_max_hz, directions=AXES, damping=0.0,
                                         damping_model="viscous", workdir=workdir)
    xi = BETA_S * np.pi * carrier.natural_frequency_hz
    return replace(carrier, damping=xi, stiffness_damping_beta_s=BETA_S), report


def validate(work_dir: Path, f_min_hz=F_MIN_HZ, f_max_hz=F_MAX_HZ, modes_factor=3.0, reference_modes_factor=3.0,
             points_per_interval=10) -> BusValidation:
    from impmob_uq.fe.nastran_bdf import convert_bdf

    work_dir = Path(work_dir)
    conv = convert_bdf(BUS_BDF, work_dir / "deck", units="mm-N-t", conm2="skip")
    units = _units(conv)
    t0 = time.perf_counter()
    carrier, report = build_carrier(conv, modes_factor * f_max_hz)
    t1 = time.perf_counter()
    f, ref, coupled_f, _wall = coupled_reference(conv, units, f_min_hz, f_max_hz, reference_modes_factor * f_max_hz,
                                                 points_per_interval=points_per_interval)
    t2 = time.perf_counter()
    rows = []
    for a, ax in enumerate(AXES):
        h = impmob_response(carrier, units, f, ax)
        for k, u in enumerate(units):
            r_ref = math.sqrt(np.trapezoid(np.abs(ref[ax][:, k, a]) ** 2, f))
            r_imp = math.sqrt(np.trapezoid(np.abs(h[:, k, a]) ** 2, f))
            rows.append((u.name, ax, r_ref / 9.80665, r_imp / 9.80665, 100 * (r_imp / r_ref - 1)))
    return BusValidation(rows, f, carrier.n_modes, int(coupled_f.size), t1 - t0, t2 - t1, list(report.notes))


def table_markdown(v: BusValidation, f_min_hz=F_MIN_HZ, f_max_hz=F_MAX_HZ, timings: bool = True) -> str:
    head = (f"Interface acceleration rms per unit base ASD of 1 g^2/Hz, {f_min_hz:g}-{f_max_hz:g} Hz, on CalculiX's "
            f"steady-state grid ({v.f_hz.size} frequencies); carrier modes to {3 * f_max_hz:g} Hz ({v.carrier_modes}) "
            "with the damped static residual; reference: coupled CalculiX, Rayleigh beta = "
            f"{BETA_S:g} s, {v.coupled_modes} coupled modes listed.")
    out = [head, "",
           "| unit | axis | CalculiX [g rms] | impedance/mobility [g rms] | error [%] |",
           "|---|---|---:|---:|---:|"]
    for name, ax, a, b, e in v.table:
        out.append(f"| {name} | {ax} | {a:.4f} | {b:.4f} | {e:+.3f} |")
    worst = max(abs(r[4]) for r in v.table)
    tail = f"largest |error|: {worst:.3f} %"
    if timings:
        tail += f"; carrier build {v.carrier_s:.1f} s, coupled reference {v.reference_s:.1f} s"
    out += ["", tail]
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--work", default=None, help="folder for the converted deck (default: a temporary one)")
    args = p.parse_args(argv)
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        v = validate(Path(args.work or tmp))
    print(table_markdown(v))
    (HERE / "validation.md").write_text("# bus_bdf: impedance/mobility against the coupled CalculiX run\n\n"
                                        "Written by `python studies/bus_bdf/validate_bus.py`.\n\n"
                                        + table_markdown(v, timings=False))
    return 0


if __name__ == "__main__":
    sys.exit(main())
