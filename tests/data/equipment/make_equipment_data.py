"""Writes the synthetic equipment test data of this folder (from the repository root:
``python tests/data/equipment/make_equipment_data.py``). Every file is synthetic: the exact
apparent mass of a known modal unit (with 1 % complex noise, fixed seed, where README.md says
so), or the Craig-Bampton reduction of the small FE box of tests/test_craig_bampton.py."""

import sys
from pathlib import Path

import numpy as np

from impmob_uq.equipment.craig_bampton import craig_bampton_reduce
from impmob_uq.equipment.measured import FrfMatrix
from impmob_uq.io.frf_files import write_frf_csv, write_frf_uff
from impmob_uq.physics.impedance import apparent_mass

HERE = Path(__file__).resolve().parent
F = np.geomspace(10.0, 2500.0, 2000)  # df/f = 0.28 %: peaks of Q = 25 within 0.5 % (measured.py)
F_UFF = np.geomspace(10.0, 2500.0, 600)
# the "measured" unit: modes at 120, 310, 780 Hz, participation (x, y, z) per mode, residual mass
FN, XI = np.array([120.0, 310.0, 780.0]), np.array([0.02, 0.03, 0.025])
L = np.array([[0.3, 0.2, 2.0], [1.2, -0.1, np.sqrt(2.0)], [0.1, 0.6, 1.0]])  # [kg^1/2]
MB = np.diag([2.6, 2.5, 1.5])  # [kg]


def main():
    m = apparent_mass(2 * np.pi * F, FN, XI, L, MB)
    rng = np.random.default_rng(11)
    noise = 0.01 * (rng.normal(size=m.shape) + 1j * rng.normal(size=m.shape)) / np.sqrt(2)
    z = FrfMatrix(F, (m * (1 + noise))[:, 2:3, 2:3], ("z",), "apparent_mass", "synthetic")
    write_frf_csv(HERE / "box_measured_z.csv", z, header=(
        "SYNTHETIC apparent mass [kg] along z of a modal unit (120, 310, 780 Hz; m_eff 4, 2, 1 kg;\n"
        "residual 1.5 kg) with 1 % complex noise (seed 11); written by make_equipment_data.py"))
    m_uff = apparent_mass(2 * np.pi * F_UFF, FN, XI, L, MB)
    write_frf_uff(HERE / "box_measured_xyz.uff", FrfMatrix(F_UFF, m_uff, ("x", "y", "z"), "apparent_mass", "synthetic"))
    sys.path.insert(0, str(HERE.parents[1]))
    from test_craig_bampton import box_matrices

    K, M, _ = box_matrices()
    cb = craig_bampton_reduce(K, M, [0, 1, 8, 9], boundary_dofs=["A.z", "A.ry", "B.z", "B.ry"])
    np.savez(HERE / "cb_box.npz", boundary_mass=cb.boundary_mass, coupling_mass=cb.coupling_mass,
             modal_frequency_hz=cb.modal_frequency_hz, boundary_stiffness=cb.boundary_stiffness,
             boundary_dofs=np.array(cb.boundary_dofs))


if __name__ == "__main__":
    main()
