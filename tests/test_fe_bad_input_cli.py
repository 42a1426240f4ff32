"""Bad FE carrier input through the CLI door (issue #14, "Bad input").

Each broken study goes through ``impmob-uq run``: exit status 2, one message that starts with
``error:`` and names what is wrong, no traceback, and no results folder. The library-level errors
are tested where they are raised (test_fe_user_deck.py, test_nastran_bdf.py, test_nastran_op2.py);
this file checks that each one reaches the analyst the same way, whether it is found while the
study file is read (keys) or while the carrier is built (CalculiX, pyNastran).
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from test_carrier_cache import STUDY, _strip_bdf

from impmob_uq.cli import main

DATA = Path(__file__).parent / "data"
HAVE_CCX = shutil.which("ccx") is not None
needs_ccx = pytest.mark.skipif(not HAVE_CCX, reason="CalculiX 'ccx' not on PATH (apt-get install calculix-ccx)")


def _write(tmp_path: Path, text: str, deck_edit=None) -> Path:
    for f in ("cantilever.inp", "cantilever_mesh.inp"):
        shutil.copy(DATA / "fe_deck" / f, tmp_path / f)
    if deck_edit is not None:
        deck = tmp_path / "cantilever.inp"
        deck.write_text(deck_edit(deck.read_text()))
    path = tmp_path / "beam_deck.toml"
    path.write_text(text)
    return path


def _refused(tmp_path, capsys, path: Path, *needles: str) -> str:
    out = tmp_path / "results"
    rc = main(["run", str(path), "-o", str(out), "--quiet"])
    err = capsys.readouterr().err
    assert rc == 2, err
    assert err.startswith("error: ") and "Traceback" not in err, err
    for n in needles:
        assert n in err, (n, err)
    assert not out.exists() or not any(out.iterdir())  # nothing half-written
    return err


@pytest.mark.calculix
@needs_ccx
def test_deck_calculix_refuses_surfaces_its_error_text(tmp_path, capsys):
    path = _write(tmp_path, STUDY, lambda t: t.replace("*DENSITY", "*DENSITTY"))
    _refused(tmp_path, capsys, path, "carrier.deck", "DENSITTY")


@pytest.mark.calculix
@needs_ccx
def test_deck_with_zero_mass_in_a_base_direction(tmp_path, capsys):
    # every beam node held along x: the base cannot move the carrier along x
    text = STUDY.replace('directions = ["z"]', 'directions = ["x", "z"]')
    path = _write(tmp_path, text, lambda t: t + "*BOUNDARY\nNBEAM, 1, 1\n")
    _refused(tmp_path, capsys, path, "'x'", "zero mass")


def test_missing_node_set(tmp_path, capsys):
    text = STUDY.replace("position_m = [1.0, 0.0, 0.0]", 'node_set = "NO_SUCH_SET"')
    _refused(tmp_path, capsys, _write(tmp_path, text), "NO_SUCH_SET")


def test_interface_point_off_the_mesh_names_the_closest_node(tmp_path, capsys):
    # the beam ends at x = 1 m (node 65); 0.2 m beyond it, far outside the 1 mm tolerance
    text = STUDY.replace("position_m = [1.0, 0.0, 0.0]", "position_m = [1.2, 0.0, 0.0]")
    _refused(tmp_path, capsys, _write(tmp_path, text), "the closest node is 65", "0.2 m away")


def _bdf_study(tmp_path, units="m-N-s") -> str:
    return (STUDY.replace('kind = "calculix"', f'kind = "nastran_bdf"\nunits = "{units}"')
            .replace('deck = "cantilever.inp"', 'deck = "strip.bdf"')
            .replace("position_m = [1.0, 0.0, 0.0]", "node = 21"))


def test_unsupported_nastran_cards_listed_with_their_count(tmp_path, capsys):
    pytest.importorskip("pyNastran")
    deck = _strip_bdf(tmp_path / "strip.bdf")
    # two solid elements and their property (a block glued on the root): structural cards the
    # converter does not take
    extra = ["GRID,1001,,0.,0.,0.01", "GRID,1002,,0.05,0.,0.01", "PSOLID,7,1",
             "CTETRA,901,7,1,2,22,1001", "CTETRA,902,7,2,23,22,1002"]
    deck.write_text(deck.read_text().replace("ENDDATA", "\n".join(extra) + "\nENDDATA"))
    _refused(tmp_path, capsys, _write(tmp_path, _bdf_study(tmp_path)), "CTETRA", "x2", "PSOLID")


def test_unknown_or_inconsistent_units(tmp_path, capsys):
    pytest.importorskip("pyNastran")
    _strip_bdf(tmp_path / "strip.bdf")
    _refused(tmp_path, capsys, _write(tmp_path, _bdf_study(tmp_path, units="mm-N-kg")), "units", "mm-N-kg")


def test_op2_without_the_interface_grid(tmp_path, capsys):
    pytest.importorskip("pyNastran")
    shutil.copy(DATA / "nastran" / "plate_py.op2", tmp_path / "plate_py.op2")
    text = (STUDY.replace('kind = "calculix"', 'kind = "nastran_op2"\nunits = "in-lbf-s"')
            .replace('deck = "cantilever.inp"', 'deck = "plate_py.op2"').replace('cache_dir = "cache"\n', "")
            .replace("position_m = [1.0, 0.0, 0.0]", "node = 9999"))
    _refused(tmp_path, capsys, _write(tmp_path, text), "9999", "DISP(PLOT) = ALL")
