"""Rigid-body base motion in the fused kernel (issue 15 item 1, candidate 1 of this session).

A carrier mode has omega_n > 0 (Carrier rejects 0): the rigid-body motion is not a mode of the
BLAS product but the frequency-independent term R of the free interface acceleration
A0 = R + omega^2 sum_n h_n Q_n (Eqs. 21-22, ``Carrier.rigid_shapes``), which the symmetric
kernel adds once per block row, outside the product. These tests put 1 and 6 rigid-body base
directions (x, y, z and the rotations about the origin) under a clamped frame grillage with
four 1-DOF units (translation and rotation DOFs) and check the compiled kernel against

* the direct solve of the assembled carrier + units (tests/models.py direct_solve_units, no
  impedance/mobility code): 1e-9 relative to each channel's largest value, the carrier's full
  modal base (its G_res is zero to rounding) against a direct solve differs by the
  eigen-decomposition's rounding (measured <= 2.1e-12);
* the pure-numpy path: 1e-12 (the two differ only in the order of operations, ~1e-14).
"""

import numpy as np
import pytest

from impmob_uq.errors import InputError
from impmob_uq.model import Carrier, CoupledSystem, EquipmentUnit, Excitation, Source
from impmob_uq.solver import solve
from impmob_uq.units import G0

from models import AssembledUnit, direct_solve_units, grillage, modal_carrier

pytest.importorskip("impmob_uq.physics.fused")

DIRECTIONS = ("x", "y", "z", "rx", "ry", "rz")
F_HZ = np.geomspace(5.0, 400.0, 80)


class Flat:
    def __init__(self, level):
        self.level = level

    def asd_at(self, f):
        return np.full(np.shape(f), self.level)


def _rigid_vectors(K, nodes, dof):
    """Rigid-body base vectors (n, 6) of the free DOFs: translations, then rotations about the
    origin (translation theta x p of each node, its rotation DOFs theta)."""
    r = np.zeros((K.shape[0], 6))
    for n, p in enumerate(nodes):
        for k in range(6):
            try:
                i = dof(n, k)
            except KeyError:  # a clamped corner
                continue
            if k < 3:
                r[i, k] = 1.0
                for a in range(3):  # translation of the node per unit rotation about axis a
                    r[i, 3 + a] = np.cross(np.eye(3)[a], p)[k]
            else:
                r[i, k] = 1.0
    return r


@pytest.fixture(scope="module")
def frame():
    K, M, nodes, dof, _ = grillage()
    r = _rigid_vectors(K, nodes, dof)
    # four units: node 7 along z, node 8 along x, node 12 about x, node 13 along y
    picks = [(7, 2, "N7.z"), (8, 0, "N8.x"), (12, 3, "N12.rx"), (13, 1, "N13.y")]
    dofs = [dof(n, k) for n, k, _ in picks]
    labels = [lab for _, _, lab in picks]
    specs = [(1.4, 0.5, 61.0, 0.03), (0.9, 0.3, 88.0, 0.04), (2.0e-3, 8.0e-4, 47.0, 0.05), (1.1, 0.6, 120.0, 0.03)]
    units, assembled = [], []
    for (_, _, lab), i, (m_eff, m_res, fn, xi) in zip(picks, dofs, specs):
        L = np.array([[np.sqrt(m_eff)]])
        units.append(EquipmentUnit(name=f"U{lab}", interface_dofs=[lab], natural_frequency_hz=[fn],
                                   damping_ratio=[xi], participation=L, residual_mass=[[m_res]]))
        assembled.append(AssembledUnit([i], L, [[m_res]], [fn], xi))
    return K, M, r, dofs, labels, units, assembled


def _system(frame, directions):
    K, M, r, dofs, labels, units, _ = frame
    cols = [DIRECTIONS.index(d) for d in directions]
    car, (phi, wn, C) = modal_carrier(K, M, dofs, r[:, cols], labels, directions=directions)
    levels = [0.01 * (k + 1) for k in range(len(directions))]
    exc = Excitation(tuple(Source("base", d, Flat(lv)) for d, lv in zip(directions, levels)))
    return CoupledSystem(car, tuple(units), exc), C, cols


@pytest.mark.slow
@pytest.mark.parametrize("directions", [("z",), DIRECTIONS], ids=["1 rigid direction", "6 rigid directions"])
def test_rigid_base_motion_compiled_equals_numpy_and_the_assembled_solve(frame, directions):
    K, M, r, dofs, labels, units, assembled = frame
    system, C, cols = _system(frame, directions)
    got = solve(system, F_HZ, use_compiled=True, include_modal=False, include_free=False, check_truncation=False)
    twin = solve(system, F_HZ, use_compiled=False, include_modal=False, include_free=False, check_truncation=False)
    scale = np.max(np.abs(twin.psd), axis=0)
    assert np.max(np.abs(got.psd - twin.psd) / scale) < 1e-12
    # the oracle: per direction, the assembled solve's accelerations and forces, the PSDs summed
    # over the uncorrelated sources (input in SI: g^2/Hz x G0^2 for every base direction here)
    s_in = system.excitation.input_psd(F_HZ)
    acc = np.zeros((F_HZ.size, len(dofs)))
    frc = np.zeros((F_HZ.size, len(dofs)))
    for k, c in enumerate(cols):
        d = direct_solve_units(K, M, C, r[:, c], assembled, F_HZ)
        acc += np.abs(d["accel"][:, dofs]) ** 2 * s_in[:, k:k + 1]
        frc += np.abs(d["force"][:, dofs]) ** 2 * s_in[:, k:k + 1]
    # SI on both sides; a channel the directions do not excite (the grillage is plane: z, rx, ry
    # move it out of plane, x, y, rz in plane) is held to 1e-9 of the largest channel instead
    ch = got.channels
    for ref, q in ((acc, "accel"), (frc, "force")):
        mine = np.stack([got.psd[:, ch.index(u.name, q, lab)] * (G0**2 if q == "accel" and not lab.endswith(".rx")
                                                                 else 1.0) for lab, u in zip(labels, units)], axis=1)
        floor = 1e-12 * ref.max()
        err = np.max(np.abs(mine - ref), axis=0) / np.maximum(ref.max(axis=0), floor)
        assert np.all(err < 1e-9), (q, err)
        assert np.sum(ref.max(axis=0) > floor) >= (2 if len(directions) == 1 else 4)  # excited channels


def test_a_rigid_carrier_mode_is_refused():
    # omega_n = 0 is not a carrier mode: rigid-body motion goes in rigid_shapes (the R term)
    with pytest.raises(InputError, match=r"carrier.natural_frequency_hz: value 0.0 at index \(0,\); expected > 0"):
        Carrier(natural_frequency_hz=[0.0, 50.0], damping=[0.0, 0.02], mode_shapes=np.eye(2), participation=[1.0, 0.5],
                rigid_shapes=[[1.0, 1.0]], mass_kg=2.0)
