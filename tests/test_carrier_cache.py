"""Carrier cache (io/carrier_cache.py), the [carrier] kind "calculix" and ``impmob-uq carrier build``.

The cache tests without CalculiX use a stand-in builder; the study and CLI tests run ccx on the
small cantilever deck of tests/data/fe_deck (0.1 s a run).
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from impmob_uq.io.carrier_cache import cache_key, cached_carrier, cached_deck_carrier
from impmob_uq.io.carrier_file import read_carrier
from impmob_uq.model import Carrier

DATA = Path(__file__).parent / "data" / "fe_deck"
HAVE_CCX = shutil.which("ccx") is not None
needs_ccx = pytest.mark.skipif(not HAVE_CCX, reason="CalculiX 'ccx' not on PATH (apt-get install calculix-ccx)")


def _toy():
    return Carrier(natural_frequency_hz=[100.0, 250.0], damping=[0.02, 0.02], mode_shapes=[[0.5], [0.3]],
                   participation=[[0.8], [0.2]], rigid_shapes=[[1.0]], mass_kg=2.0, dof_labels=("A.z",))


def test_cache_builds_once_then_reads_and_rebuilds_on_a_new_key(tmp_path):
    calls = []

    def build():
        calls.append(1)
        return _toy(), {"source": "toy"}

    parts = {"files": [["deck.inp", "abc"]], "max_frequency_hz": 500.0}
    c1, m1, hit1 = cached_carrier(tmp_path, "deck", parts, build)
    c2, m2, hit2 = cached_carrier(tmp_path, "deck", parts, build)
    assert (hit1, hit2, len(calls)) == (False, True, 1)
    np.testing.assert_array_equal(c2.natural_frequency_hz, c1.natural_frequency_hz)
    assert m2["cache_key"] == cache_key(parts) and m2["source"] == "toy"
    # another content hash: another file, built again
    _, _, hit3 = cached_carrier(tmp_path, "deck", {**parts, "files": [["deck.inp", "abd"]]}, build)
    assert not hit3 and len(calls) == 2 and len(list(tmp_path.glob("deck-*.json"))) == 2
    # a file whose stored key does not match (edited by hand) is rebuilt; rebuild=True forces it
    path = Path(m1["cache_path"])
    data = json.loads(path.read_text())
    data["metadata"]["cache_key"] = "0" * 64
    path.write_text(json.dumps(data))
    assert not cached_carrier(tmp_path, "deck", parts, build)[2] and len(calls) == 3
    assert not cached_carrier(tmp_path, "deck", parts, build, rebuild=True)[2] and len(calls) == 4
    assert not list(tmp_path.glob("*.tmp"))  # atomic writes leave no temporary file


def test_key_is_canonical():
    assert cache_key({"a": 1, "b": [1, 2]}) == cache_key({"b": [1, 2], "a": 1})
    assert cache_key({"a": 1}) != cache_key({"a": 2})


@pytest.mark.calculix
@needs_ccx
def test_deck_cache_follows_the_content_of_the_includes(tmp_path, monkeypatch):
    from impmob_uq.fe import user_deck
    from impmob_uq.fe.user_deck import InterfacePoint

    for f in ("cantilever.inp", "cantilever_mesh.inp"):
        shutil.copy(DATA / f, tmp_path / f)
    runs = []
    real = user_deck.run_ccx
    monkeypatch.setattr(user_deck, "run_ccx", lambda *a, **k: runs.append(1) or real(*a, **k))
    pts = [InterfacePoint("TIP", node=65, dofs=("z",))]
    kw = dict(directions=("z",), damping=0.01)
    c1, m1, hit = cached_deck_carrier(tmp_path / "cantilever.inp", pts, 500.0, **kw)
    assert not hit and len(runs) == 1 and Path(m1["cache_path"]).parent == tmp_path / ".carrier_cache"
    assert m1["report"]["n_modes"] == c1.n_modes and any("G" in ln for ln in m1["report_lines"])
    c2, _, hit = cached_deck_carrier(tmp_path / "cantilever.inp", pts, 500.0, **kw)
    assert hit and len(runs) == 1
    np.testing.assert_array_equal(c2.mode_shapes, c1.mode_shapes)
    # other settings -> another key
    assert not cached_deck_carrier(tmp_path / "cantilever.inp", pts, 400.0, **kw)[2]
    # the included mesh edited (the beam 1 % longer): rebuilt, and the carrier moves
    mesh = (tmp_path / "cantilever_mesh.inp").read_text().replace("\n65, 1, 0., 0.", "\n65, 1.01, 0., 0.")
    assert mesh != (tmp_path / "cantilever_mesh.inp").read_text()
    (tmp_path / "cantilever_mesh.inp").write_text(mesh)
    c3, _, hit = cached_deck_carrier(tmp_path / "cantilever.inp", pts, 500.0, **kw)
    assert not hit and c3.natural_frequency_hz[0] < c1.natural_frequency_hz[0]


STUDY = """
[study]
name = "beam_deck"

[frequency]
min_hz = 20
max_hz = 150
points = 100

[carrier]
kind = "calculix"
deck = "cantilever.inp"
directions = ["z"]
damping = 0.02
cache_dir = "cache"

[[carrier.interface]]
name = "BOX"
position_m = [1.0, 0.0, 0.0]
dofs = ["z"]

[[units]]
name = "BOX"
total_mass_kg = 0.3
modes = [[60.0, 0.2]]
q = 20

[excitation]
direction = "z"
generic = "gevs_qualification"

[[parameter_sets]]
target = "unit:*.frequency[*]"
distribution = { dist = "lognormal", median = 1.0, cov = 0.1 }

[sampling]
seed = 1

[sampling.monte_carlo]
n = 8
"""


def _study(tmp_path, text=STUDY) -> Path:
    for f in ("cantilever.inp", "cantilever_mesh.inp"):
        shutil.copy(DATA / f, tmp_path / f)
    path = tmp_path / "beam_deck.toml"
    path.write_text(text)
    return path


@pytest.mark.calculix
@needs_ccx
def test_study_with_a_calculix_carrier_loads_and_uses_the_cache(tmp_path, monkeypatch):
    from impmob_uq.fe import user_deck
    from impmob_uq.study.config import load_study

    path = _study(tmp_path)
    s = load_study(path)
    car = s.system.carrier
    # 3x the top analysis frequency by default: the modes below 450 Hz, 4 in the x-y plane and 3
    # along z (16.8, 105, 294 Hz, within 0.2 % of Euler-Bernoulli: test_fe_user_deck.py)
    assert car.dof_labels == ("BOX.z",) and car.direction_labels == ("z",)
    assert s.carrier.kind == "calculix" and s.carrier.source == (tmp_path / "cantilever.inp").resolve()
    assert car.n_modes == 7 and car.natural_frequency_hz.max() < 450.0
    fz = car.natural_frequency_hz[np.abs(car.participation[:, 0]) > 1e-3]
    np.testing.assert_allclose(fz, [16.79, 105.07, 293.51], rtol=1e-3)
    assert s.carrier.metadata["report"]["mass_kg"] == pytest.approx(1.56, rel=1e-6)
    assert len(list((tmp_path / "cache").glob("cantilever-*.json"))) == 1
    rows = [r for r in s.provenance if "deck" in str(r.as_dict())]
    assert rows  # the deck's provenance row
    # a second load (e.g. the UQ run's) never reruns FE
    monkeypatch.setattr(user_deck, "run_ccx", lambda *a, **k: pytest.fail("ccx rerun"))
    s2 = load_study(path)
    np.testing.assert_array_equal(s2.system.carrier.mode_shapes, car.mode_shapes)


@pytest.mark.calculix
@needs_ccx
def test_study_problems_name_the_key(tmp_path):
    from impmob_uq.study.config import validate_study

    bad = STUDY.replace('position_m = [1.0, 0.0, 0.0]', 'position_m = [1.2, 0.0, 0.0]')
    probs = validate_study(_study(tmp_path, bad))
    assert any(p.startswith("carrier.interface[0]: interface point 'BOX'.position_m") and "closest node is 65" in p
               for p in probs), probs
    bad = STUDY.replace('directions = ["z"]', 'directions = ["z", "w"]').replace("cache_dir", "cache_folder")
    probs = validate_study(_study(tmp_path, bad))
    assert any(p.startswith("carrier.directions:") for p in probs), probs
    assert any(p.startswith("carrier.cache_folder: unknown key") for p in probs), probs
    bad = STUDY.replace('dofs = ["z"]', 'dofs = ["z"]\nnode_set = "NMID"')
    probs = validate_study(_study(tmp_path, bad))
    assert any(p.startswith("carrier.interface[0]: give only one of") for p in probs), probs
    bad = STUDY.replace('deck = "cantilever.inp"', 'deck = "nothing.inp"')
    probs = validate_study(_study(tmp_path, bad))
    assert any(p.startswith("carrier.deck: CalculiX deck 'nothing.inp' not found") for p in probs), probs


@pytest.mark.calculix
@needs_ccx
def test_cli_carrier_build_prints_the_checks(tmp_path, capsys):
    from impmob_uq.cli import main

    path = _study(tmp_path)
    out = tmp_path / "beam_carrier.json"
    assert main(["carrier", "build", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "carrier built" in text and "direction z" in text and "positive definite" in text
    car, meta = read_carrier(out)
    assert car.dof_labels == ("BOX.z",) and meta["report"]["n_modes"] == car.n_modes
    assert main(["carrier", "build", str(path)]) == 0
    assert "carrier from the cache" in capsys.readouterr().out
    # bad input: one message, no traceback, exit status 2
    bad = _study(tmp_path, STUDY.replace('deck = "cantilever.inp"', 'deck = "nothing.inp"'))
    assert main(["carrier", "build", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "carrier.deck" in err and "Traceback" not in err
    plate = _study(tmp_path, STUDY.replace('kind = "calculix"', 'kind = "plate"'))
    assert main(["carrier", "build", str(plate)]) == 2
    assert "needs a carrier built by CalculiX" in capsys.readouterr().err


def _strip_bdf(path: Path) -> Path:
    """A steel strip 1 m x 0.1 m x 10 mm of 20 x 2 CQUAD4, clamped at x = 0 (SPC1 123456)."""
    nx, ny = 20, 2
    lines = ["SOL 103", "CEND", "SPC = 1", "BEGIN BULK", "MAT1,1,2.1+11,,0.3,7800.", "PSHELL,1,1,0.01,1,,1"]
    gid = {}
    for j in range(ny + 1):
        for i in range(nx + 1):
            g = 1 + i + (nx + 1) * j
            gid[i, j] = g
            lines.append(f"GRID,{g},,{i / nx:.6f},{0.1 * j / ny:.6f},0.")
    e = 1
    for j in range(ny):
        for i in range(nx):
            lines.append(f"CQUAD4,{e},1,{gid[i, j]},{gid[i + 1, j]},{gid[i + 1, j + 1]},{gid[i, j + 1]}")
            e += 1
    lines += ["SPC1,1,123456," + ",".join(str(gid[0, j]) for j in range(ny + 1)), "ENDDATA"]
    path.write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.calculix
@needs_ccx
def test_study_with_a_nastran_bdf_carrier(tmp_path):
    pytest.importorskip("pyNastran")
    from impmob_uq.study.config import load_study

    _strip_bdf(tmp_path / "strip.bdf")
    text = (STUDY.replace('kind = "calculix"', 'kind = "nastran_bdf"\nunits = "m-N-s"')
            .replace('deck = "cantilever.inp"', 'deck = "strip.bdf"')
            .replace("position_m = [1.0, 0.0, 0.0]", "node = 21"))
    path = tmp_path / "strip.toml"
    path.write_text(text)
    s = load_study(path)
    car = s.system.carrier
    assert s.carrier.kind == "nastran_bdf" and s.carrier.source == (tmp_path / "strip.bdf").resolve()
    assert car.dof_labels == ("BOX.z",)
    # the GRID ids are the node ids; the mass is rho x volume (EMAS of the converted S4 shells)
    assert s.carrier.metadata["report"]["interface_nodes"] == {"BOX": 21}
    assert s.carrier.metadata["report"]["mass_kg"] == pytest.approx(7800 * 1.0 * 0.1 * 0.01, rel=1e-6)
    # first bending mode of the clamped strip against Euler-Bernoulli with E (b/L = 0.1: the plate
    # stiffening 1/(1 - nu^2) acts only near the root; within 3 %)
    ei = 2.1e11 * 0.1 * 0.01**3 / 12
    f1 = 1.875104069**2 / (2 * np.pi) * np.sqrt(ei / (7800 * 0.1 * 0.01))
    assert car.natural_frequency_hz[0] == pytest.approx(f1, rel=0.03)
    assert s.carrier.metadata["conversion"]["units"] == "m-N-s"
    # S4 runs as C3D8I: participation from the steady-state step; the first mode's effective mass
    # is the Euler-Bernoulli 0.6131 of the mass within 1 % (CalculiX's *FREQUENCY table: 9x it)
    assert car.participation[0, 0] ** 2 == pytest.approx(0.6131 * 7.8, rel=0.01)


def test_nastran_op2_kind_is_wired(tmp_path):
    """kind = 'nastran_op2' reads its keys (no FE run); problems name the key."""
    from impmob_uq.study.config import validate_study

    text = (STUDY.replace('kind = "calculix"', 'kind = "nastran_op2"\nunits = "m-N-s"')
            .replace('deck = "cantilever.inp"', 'deck = "run.op2"').replace('cache_dir = "cache"\n', ""))
    path = tmp_path / "op2.toml"
    path.write_text(text)
    probs = validate_study(path)
    assert any(p.startswith("carrier.deck: Nastran OP2 file 'run.op2' not found") for p in probs), probs
    assert any(p.startswith("carrier.interface[0]: an OP2 carrier takes its interface points by node") for p in probs)


@pytest.mark.calculix
@needs_ccx
def test_cached_carrier_is_used_on_a_machine_without_ccx(tmp_path, monkeypatch):
    from impmob_uq.errors import FEError
    from impmob_uq.fe import calculix
    from impmob_uq.fe.user_deck import InterfacePoint

    pts = [InterfacePoint("TIP", node=65)]
    kw = dict(directions=("z",), damping=0.01, cache_dir=tmp_path)
    c1, _, _ = cached_deck_carrier(DATA / "cantilever.inp", pts, 500.0, **kw)

    def missing(*a, **k):
        raise FEError("CalculiX 'ccx' was not found on PATH")

    monkeypatch.setattr(calculix, "ccx_version", missing)
    c2, _, hit = cached_deck_carrier(DATA / "cantilever.inp", pts, 500.0, **kw)
    assert hit
    np.testing.assert_array_equal(c2.mode_shapes, c1.mode_shapes)
    with pytest.raises(FEError, match="not found"):  # other settings: nothing cached, ccx needed
        cached_deck_carrier(DATA / "cantilever.inp", pts, 400.0, **kw)
