"""The shipped equipment study (issue 11): a 6-DOF table unit on four feet and a measured unit.

studies/metop_panel_equipment.toml is studies/metop_panel_uq_plate.toml with MEPED given as an
effective-mass table on four feet and SSPA-A as a (synthetic) measured apparent mass. Checks:
* the measured SSPA-A is its Table 2 model plus 1 % complex noise, so swapped into the plate twin
  for the modal SSPA-A it gives the same coupled rms within the noise (measured 0.6 %; bound 1 %);
* the table unit's rigid mass is what the file states (9.5 kg, CG 0.08 m above the reference
  point, box inertia), so its residual is the rigid mass less Table 2's 8.216 kg;
* levels of a unit on feet come from its reference point (the base motion a shaker imposes),
  and the study runs end to end with a results folder and report.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.io.results import read_results, write_results
from impmob_uq.solver import solve
from impmob_uq.study.config import load_study
from impmob_uq.study.levels_stage import level_channels
from impmob_uq.study.run import run_study

STUDIES = Path(__file__).resolve().parents[1] / "studies"


@pytest.fixture(scope="module")
def studies():
    return load_study(STUDIES / "metop_panel_equipment.toml"), load_study(STUDIES / "metop_panel_uq_plate.toml")


def _unit(study, name):
    return next(u for u in study.system.units if u.name == name)


def test_units_are_what_the_file_says(studies):
    eq, _ = studies
    meped, sspa = _unit(eq, "MEPED"), _unit(eq, "SSPA-A")
    assert meped.attachment.shape == (4, 3)  # four z feet on the reference DOFs z, rx, ry
    assert meped.interface_dofs == ("MEPED.f1.z", "MEPED.f2.z", "MEPED.f3.z", "MEPED.f4.z")
    assert sspa.n_modes == 0 and sspa.interface_dofs == ("SSPA-A.z",)
    rigid = meped.rigid_mass  # m_B + sum L^T L = the rigid mass about O
    assert rigid[0, 0] == pytest.approx(9.5, rel=1e-9)
    # rx about O: Ixx + m z_cg^2 = 0.0519 + 9.5 * 0.08^2 (parallel axis)
    assert rigid[1, 1] == pytest.approx(0.0519 + 9.5 * 0.08**2, rel=1e-9)
    assert meped.residual_mass[0, 0] == pytest.approx(9.5 - 8.216, rel=1e-4)  # Table 2 sums to 8.216 kg
    assert eq.space.dimension == 44 and not any(n.startswith("SSPA-A.") for n in eq.space.names)


def test_measured_unit_reproduces_its_modal_twin_within_the_noise(studies):
    eq, plate = studies
    units = tuple(_unit(eq, "SSPA-A") if u.name == "SSPA-A" else u for u in plate.system.units)
    modal = solve(plate.system, plate.f_hz)
    measured = solve(replace(plate.system, units=units), plate.f_hz)
    i = modal.channels.index("SSPA-A", "accel", "SSPA-A.z")
    j = measured.channels.index("SSPA-A", "accel", "SSPA-A.z")
    assert measured.grms()[j] == pytest.approx(modal.grms()[i], rel=1e-2)


def test_levels_of_a_unit_on_feet_come_from_its_reference_point(studies):
    eq, _ = studies
    dof, acc, frc, free = level_channels(_unit(eq, "MEPED"), "z")
    assert (dof, acc["quantity"], frc["quantity"], free["dof"]) == ("MEPED.z", "ref_accel", "ref_force", "MEPED.f1.z")
    dof, acc, _, _ = level_channels(_unit(eq, "EPC-A"), "z")
    assert (dof, acc["quantity"]) == ("EPC-A.z", "accel")


@pytest.mark.slow
def test_study_runs_end_to_end(studies, tmp_path):
    eq, _ = studies
    result = run_study(eq, n_monte_carlo=24, quiet=True)
    summary = result.summary.set_index("unit")
    assert summary.loc["MEPED", "channel"] == "MEPED/ref_accel/MEPED.z"
    assert np.isfinite(summary["qualification_grms"]).all()
    forces = result.table("levels/force_limits").set_index("unit")
    assert "several feet" in forces.loc["MEPED", "error"] and "measured" in forces.loc["SSPA-A", "error"]
    folder = write_results(result, tmp_path, report=False, quiet=True)
    assert read_results(folder).frame("summary")["unit"].tolist()[0] == "MEPED"
