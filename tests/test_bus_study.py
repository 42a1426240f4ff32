"""The shipped bus study (issue 14): a Nastran deck as the carrier, its CONM2 boxes as units,
base input along x, y and z as load cases.

What is checked: the carrier is the converted deck without its boxes (``conm2 = "skip"``: the
31.137 kg structure of make_bus.py, not 103 kg with the boxes counted twice), with Rayleigh
damping xi_n = beta omega_n / 2; every box is a 3-DOF unit at its mounting grid carrying its
CONM2 mass; the three cases drive the three axes. The physics of this model against a coupled
CalculiX run is tests/test_nastran_bdf.py's bus validation (0.27 %)."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.study.config import StudyError, load_study

BUS = Path(__file__).resolve().parents[1] / "studies" / "bus_bdf"
pytestmark = [pytest.mark.calculix, pytest.mark.slow,
              pytest.mark.skipif(shutil.which("ccx") is None, reason="needs the CalculiX ccx binary")]
pytest.importorskip("pyNastran")


def test_bus_study_is_the_deck_without_its_boxes_and_the_boxes_as_units():
    study = load_study(BUS / "bus_bdf.toml")
    car = study.system.carrier
    assert car.mass_kg == pytest.approx(31.1368, rel=1e-4)
    assert car.direction_labels == ("x", "y", "z") and car.n_modes == 29
    np.testing.assert_allclose(car.damping, 6.4e-5 * np.pi * car.natural_frequency_hz, rtol=1e-12)
    masses = {u.name: u.rigid_mass[0, 0] for u in study.system.units}
    assert masses == pytest.approx({"OBC": 12.0, "PCDU": 6.0, "BAT": 15.0, "XPDR": 8.0, "RW": 10.0, "STR": 5.0,
                                    "GYRO": 9.0, "MTQ": 7.0})
    assert [c.direction for c in study.load_cases] == ["x", "y", "z"]
    z = study.for_load_case("z")
    assert z.system.excitation.sources[0].location == "z"


def test_conm2_key_belongs_to_a_nastran_deck(tmp_path):
    text = (BUS / "bus_bdf.toml").read_text().replace('kind = "nastran_bdf"', 'kind = "calculix"')
    with pytest.raises(StudyError, match=r"carrier.conm2: not used by a carrier of kind 'calculix'"):
        load_study(text, base_dir=BUS)
