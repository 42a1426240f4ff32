"""Writes the SYNTHETIC "measured" apparent mass of SSPA-A used by studies/metop_panel_equipment.toml.

No test produced these numbers. They stand for what a heritage unit's base-drive test delivers:
the apparent mass [kg] along z (interface force per base acceleration, paper Eq. 14) on the test's
log grid. They are the exact Eq. 16 apparent mass of SSPA-A's Table 2 model (one mode at 1099 Hz
carrying 3.19 kg, Q = 20, residual 0.61 kg of its assumed 3.8 kg), with 1 % complex
multiplicative noise (seed 1099) for the test's scatter, on 2400 points from 10 to 2500 Hz
(df/f = 0.23 %, finer than the 1/(10 Q) = 0.5 % a Q = 20 peak needs, docs/study_file_measured.md).

Run from the repository root: ``python studies/equipment/make_sspa_base_drive.py``.
"""

from pathlib import Path

import numpy as np

from impmob_uq.equipment.measured import FrfMatrix
from impmob_uq.io.frf_files import write_frf_csv
from impmob_uq.physics.impedance import apparent_mass

OUT = Path(__file__).resolve().parents[1] / "data" / "sspa_a_base_drive.csv"
F_HZ = np.geomspace(10.0, 2500.0, 2400)
FN_HZ, M_EFF_KG, TOTAL_KG, Q = 1099.0, 3.19, 3.8, 20.0


def main() -> Path:
    m = apparent_mass(2 * np.pi * F_HZ, np.array([FN_HZ]), np.array([0.5 / Q]),
                      np.sqrt([[M_EFF_KG]]), np.array([[TOTAL_KG - M_EFF_KG]]))
    rng = np.random.default_rng(1099)
    noise = 0.01 * (rng.normal(size=m.shape) + 1j * rng.normal(size=m.shape)) / np.sqrt(2)
    frf = FrfMatrix(F_HZ, m * (1 + noise), ("z",), "apparent_mass", "synthetic")
    return write_frf_csv(OUT, frf, header=(
        "provenance: synthetic: Table 2 model of SSPA-A (paper) with 1 % complex noise, no test behind it\n"
        "SYNTHETIC apparent mass [kg] along z of SSPA-A from a base-drive test that was never run:\n"
        "Eq. 16 of its Table 2 model (1099 Hz, 3.19 kg effective of 3.8 kg, Q = 20) with 1 % complex\n"
        "noise (seed 1099); written by studies/equipment/make_sspa_base_drive.py"))


if __name__ == "__main__":
    print(main())
