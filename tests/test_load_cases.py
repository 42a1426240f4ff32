"""Base input along x, y and z as load cases of one study (issue 14, "any base axis").

Oracle: a 3-D lumped carrier (masses on obliquely oriented springs, so that the three axes
couple) with a spring-mass unit, assembled and solved directly for base acceleration along each
axis; the study's nominal coupled rms per load case must equal it. Each case must also equal
the same study written with a single ``[excitation]`` along that axis (the load-case machinery
adds nothing to the numbers).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import scipy.linalg as sla

from impmob_uq.errors import InputError
from impmob_uq.io.carrier_file import write_carrier
from impmob_uq.io.results import read_results, write_results
from impmob_uq.model import Carrier
from impmob_uq.physics.spectral import rms
from impmob_uq.study.config import StudyError, load_study
from impmob_uq.study.load_cases import LoadCasesResult
from impmob_uq.study.run import run_study

G0 = 9.80665
N_NODES = 4
MASS = np.array([0.9, 1.3, 0.7, 1.1])  # kg per node
BETA = 2.0e-4  # s: stiffness-proportional damping C = BETA K of the carrier
UNIT = dict(node=1, axis=0, m_eff=0.6, m_res=0.25, f=95.0, zeta=0.03)  # a unit on node 1 along x


def _spring(k, d):
    d = np.asarray(d, float) / np.linalg.norm(d)
    return k * np.outer(d, d)


def lumped_carrier():
    """K, M of the free DOFs (x, y, z per node; node i tied to the base and to node i+1 by
    springs along oblique directions) and the rigid base vectors r_x, r_y, r_z."""
    rng = np.random.default_rng(7)
    n = 3 * N_NODES
    K = np.zeros((n, n))
    for i in range(N_NODES):
        s = slice(3 * i, 3 * i + 3)
        for _ in range(3):  # three oblique ground springs per node
            K[s, s] += _spring(rng.uniform(2e5, 8e5), rng.normal(size=3))
        if i + 1 < N_NODES:
            kij = _spring(rng.uniform(1e5, 4e5), rng.normal(size=3))
            t = slice(3 * i + 3, 3 * i + 6)
            K[s, s] += kij
            K[t, t] += kij
            K[s, t] -= kij
            K[t, s] -= kij
    M = np.diag(np.repeat(MASS, 3))
    R = np.zeros((n, 3))
    for d in range(3):
        R[d::3, d] = 1.0
    return K, M, R


def carrier_file(tmp_path):
    K, M, R = lumped_carrier()
    lam, phi = sla.eigh(K, M)
    wn = np.sqrt(lam)
    labels = [f"P{i}.{a}" for i in range(N_NODES) for a in "xyz"]
    car = Carrier(natural_frequency_hz=wn / (2 * np.pi), damping=BETA * wn / 2, mode_shapes=phi.T,
                  participation=phi.T @ M @ R, rigid_shapes=R.T, mass_kg=float(MASS.sum()),
                  static_compliance=np.linalg.inv(K), dof_labels=labels, direction_labels=["x", "y", "z"])
    return write_carrier(tmp_path / "lumped.json", car)


#: the second unit of the study: 310 Hz, 0.4 kg effective of 0.5 kg, Q = 15, on node 3 along z
CAM = dict(node=3, axis=2, m_eff=0.4, m_res=0.1, f=310.0, zeta=1 / 30)


def direct_unit_accel(f_hz, axis):
    """Absolute acceleration of BOX's interface DOF per unit base acceleration along ``axis``
    (0, 1, 2): carrier + both units (residual mass + oscillator each) assembled in relative
    coordinates and solved directly."""
    K, M, R = lumped_carrier()
    n = K.shape[0]
    units = (UNIT, CAM)
    N = n + len(units)
    Kt = np.zeros((N, N)); Mt = np.zeros_like(Kt); Ct = np.zeros_like(Kt)
    Kt[:n, :n] = K; Ct[:n, :n] = BETA * K; Mt[:n, :n] = M
    r = np.zeros(N)
    r[:n] = R[:, axis]
    for i, u in enumerate(units):
        j, q = 3 * u["node"] + u["axis"], n + i
        w = 2 * np.pi * u["f"]
        Mt[j, j] += u["m_res"]
        Mt[q, q] = u["m_eff"]
        ku, cu = u["m_eff"] * w**2, 2 * u["zeta"] * u["m_eff"] * w
        for a, b, v in ((j, j, 1), (q, q, 1), (j, q, -1), (q, j, -1)):
            Kt[a, b] += v * ku
            Ct[a, b] += v * cu
        r[q] = R[j, axis]  # the oscillator moves rigidly with its interface DOF
    j = 3 * UNIT["node"] + UNIT["axis"]
    out = []
    for f in f_hz:
        om = 2 * np.pi * f
        u = np.linalg.solve(Kt + 1j * om * Ct - om**2 * Mt, -Mt @ r)
        out.append(-om**2 * u[j] + r[j])
    return np.array(out)


SPECS = {"x": 0.02, "y": 0.05, "z": 0.01}  # g^2/Hz, flat 20-2000 Hz


def study_text(carrier_path, cases=("x", "y", "z"), excitation=None):
    lines = [
        '[study]\nname = "lumped_axes"\nkind = "uq"\n',
        "[frequency]\nmin_hz = 20.0\nmax_hz = 2000.0\npoints = 400\n",
        f'[carrier]\nfile = "{carrier_path}"\n',
        '[[units]]\nname = "BOX"\ndof = "P1.x"\n'
        f'modes = [[{UNIT["f"]}, {UNIT["m_eff"]}]]\ndamping = {UNIT["zeta"]}\n'
        f'total_mass_kg = {UNIT["m_eff"] + UNIT["m_res"]}\n',
        '[[units]]\nname = "CAM"\ndof = "P3.z"\nmodes = [[310.0, 0.4]]\nq = 15\ntotal_mass_kg = 0.5\n',
    ]
    if excitation is not None:
        lines.append(f'[excitation]\ndirection = "{excitation}"\nspec = [[20, {SPECS[excitation]}], '
                     f'[2000, {SPECS[excitation]}]]\n')
    for c in cases:
        lines.append(f'[[load_cases]]\nname = "{c}"\ndirection = "{c}"\nspec = [[20, {SPECS[c]}], '
                     f'[2000, {SPECS[c]}]]\n')
    lines.append('[[parameters]]\nname = "BOX.q"\ntarget = "unit:BOX.q[*]"\n'
                 'distribution = { dist = "uniform", low = 10.0, high = 30.0 }\n')
    lines.append('[[parameters]]\nname = "carrier.stiffness"\ntarget = "carrier.stiffness"\n'
                 'distribution = { dist = "lognormal", median = 1.0, cov = 0.05 }\n')
    lines.append("[sampling]\nseed = 11\n[sampling.monte_carlo]\nmethod = \"lhs\"\nn = 24\n"
                 "[run]\nn_jobs = 1\nchunk_size = 12\n")
    return "\n".join(lines)


@pytest.fixture(scope="module")
def axes_result(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("axes")
    path = tmp / "axes.toml"
    path.write_text(study_text(carrier_file(tmp)))
    study = load_study(path)
    return tmp, study, run_study(study, quiet=True)


@pytest.mark.slow
def test_each_axis_equals_the_direct_assembled_solve(axes_result):
    _, study, result = axes_result
    assert isinstance(result, LoadCasesResult) and list(result.cases) == ["x", "y", "z"]
    f = study.f_hz
    for axis, name in enumerate("xyz"):
        nominal = result.cases[name].nominal
        col = nominal.channels.index("BOX", "accel", "P1.x")
        h = direct_unit_accel(f, axis)
        expected = rms(f, np.abs(h) ** 2 * SPECS[name])  # g rms (input in g^2/Hz, transmissibility)
        got = rms(f, nominal.psd[:, col])
        # full modal base of the 12-DOF carrier: the modal and direct solves agree to rounding
        assert got == pytest.approx(expected, rel=1e-9), name
        # the axes differ: the oblique springs couple them, but not equally
    g = [rms(f, result.cases[c].nominal.psd[:, 0]) for c in "xyz"]
    assert len({round(v, 6) for v in g}) == 3


@pytest.mark.slow
def test_a_case_equals_the_study_with_one_excitation(axes_result, tmp_path):
    tmp, study, result = axes_result
    single = tmp_path / "single.toml"
    single.write_text(study_text(tmp / "lumped.json", cases=(), excitation="y"))
    one = run_study(load_study(single), quiet=True)
    a = result.cases["y"].table("rms_statistics")
    b = one.table("rms_statistics")
    assert a.equals(b)  # same samples, same input: identical statistics


@pytest.mark.slow
def test_folder_and_side_by_side_report(axes_result, tmp_path):
    _, study, result = axes_result
    folder = write_results(result, tmp_path, report=True, quiet=True)
    assert {p.name for p in folder.iterdir()} >= {"x", "y", "z", "study.toml", "manifest.json",
                                                   "load_cases_summary.csv", "report.md", "report.html", "plots"}
    manifest = json.loads((folder / "manifest.json").read_text())
    assert [c["direction"] for c in manifest["load_cases"]] == ["x", "y", "z"]
    assert manifest["load_cases"][1]["input_grms"] == pytest.approx(np.sqrt(0.05 * 1980.0))
    assert "x/report.html" in manifest["files"] and "plots/BOX_axes.png" in manifest["files"]
    for c in "xyz":  # each case folder is a complete results folder with its own input
        sub = read_results(folder / c)
        assert sub.manifest()["study"] == c
        assert sub.input_spec().asd[0] == pytest.approx(SPECS[c])
    md = (folder / "report.md").read_text()
    summary = result.summary
    p95 = summary[(summary.load_case == "y") & (summary.unit == "BOX")]["P95_grms"].iloc[0]
    assert "| unit | x | y | z |" in md and f"{p95:.3g}" in md


def test_bad_load_cases_are_refused_with_every_problem(tmp_path):
    car = carrier_file(tmp_path)
    text = study_text(car).replace('name = "y"\ndirection = "y"', 'name = "y"\ndirection = "w"')
    text = text.replace('name = "z"\ndirection = "z"', 'name = "x"\ndirection = "z"')
    with pytest.raises(StudyError) as err:
        load_study(text, base_dir=tmp_path)
    probs = err.value.problems
    assert any(p.startswith("load_cases[1].direction") and "'w' is not a base direction" in p for p in probs)
    assert any(p.startswith("load_cases[2].name") and "used by another load case" in p for p in probs)
    both = study_text(car, cases=("x",), excitation="z")
    with pytest.raises(StudyError, match=r"excitation: not with \[\[load_cases\]\]"):
        load_study(both, base_dir=tmp_path)


@pytest.mark.slow
def test_for_load_case_names_a_known_case(axes_result):
    _, study, _ = axes_result
    assert study.for_load_case("z").system.excitation.sources[0].location == "z"
    with pytest.raises(InputError, match="not a load case"):
        study.for_load_case("q")


@pytest.mark.slow
def test_report_command_rebuilds_the_side_by_side_report(axes_result, tmp_path):
    _, study, result = axes_result
    folder = write_results(result, tmp_path, report=False, quiet=True)
    assert not (folder / "report.html").exists()
    from impmob_uq.study.report import build_report

    html, md = build_report(folder)
    assert html == folder / "report.html" and "| unit | x | y | z |" in md.read_text()
    assert "load cases: x (along x, 6.29 grms), y (along y, 9.95 grms), z (along z, 4.45 grms)" in study.describe()


def test_carrier_mass_check_is_on_the_translational_directions_only():
    # one mode; base directions z [kg] and rx [kg m^2]: sum L^2 along rx is an inertia, which may
    # exceed the mass in kg (here 4 kg m^2 against 1 kg), along z it may not
    common = dict(natural_frequency_hz=[100.0], damping=[0.02], mode_shapes=[[1.0]], rigid_shapes=[[1.0], [0.5]],
                  mass_kg=1.0, direction_labels=["z", "rx"])
    Carrier(participation=[[0.9, 2.0]], **common)
    with pytest.raises(InputError, match="total effective mass 1.21 kg exceeds carrier.mass_kg = 1 kg"):
        Carrier(participation=[[1.1, 2.0]], **common)
