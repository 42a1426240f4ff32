"""Modal-space (Woodbury) form of the coupled solve (issue 15 item 2).

Oracle: the interface form ``(I + M~ A_c) H_F = M~ A0`` solved k x k (itself checked against
assembled direct solves in test_solver.py / test_multi_foot.py). The Woodbury identity is exact,
so the two agree to rounding: 1e-10 relative is asked (the max over channels of the PSD
difference over the channel's peak).
"""

from dataclasses import replace

import numpy as np
import pytest

from impmob_uq.carriers.plate import SimplySupportedPlate
from impmob_uq.errors import InputError
from impmob_uq.model import Carrier, CoupledSystem, EquipmentUnit, Excitation
from impmob_uq.paper_data import metop_like_system
from impmob_uq.physics.coupling import (
    choose_solve_space,
    residual_factors,
    solve_space_costs,
)
from impmob_uq.solver import _modal_residual, solve
from impmob_uq.spectra import FlatSpectrum

F = np.geomspace(20.0, 2000.0, 150)


def plate_system(k, *, residual="off", n_modes=21, batch=None, damping_model="viscous"):
    """k out-of-plane interface DOFs on a simply supported plate, 21 modes; units of 6 DOFs
    (1 DOF for k < 12) with 3 modes each. residual: "off", "full" (the plate's static residual,
    full rank) or an int r (the residual of the next r plate modes: rank r)."""
    plate = SimplySupportedPlate.from_first_frequency(1.2, 0.9, 26.8, 40.0)
    m, n = plate.mode_indices(40 * 40.0 * 30)
    rng = np.random.default_rng(k)
    pts = np.column_stack([rng.uniform(0.05, 1.15, k), rng.uniform(0.05, 0.85, k)])
    phi_all = plate.shapes(m, n, pts)
    fn_all = plate.frequency_hz(m, n)
    phi, fn = phi_all[:n_modes], fn_all[:n_modes]
    labels = tuple(f"P{i}.z" for i in range(k))
    extra = {}
    if residual == "full":
        extra["static_compliance"] = plate.static_compliance(pts, 200)
    elif isinstance(residual, int):
        wn2 = (2 * np.pi * fn_all[n_modes:n_modes + residual]) ** 2
        ph = phi_all[n_modes:n_modes + residual]
        extra["residual"] = (ph / wn2[:, None]).T @ ph
    car = Carrier(natural_frequency_hz=fn, damping=np.full(n_modes, 0.02), mode_shapes=phi,
                  participation=plate.participation(m[:n_modes], n[:n_modes])[:, None],
                  rigid_shapes=np.ones((1, k)), mass_kg=26.8, dof_labels=labels, direction_labels=("z",),
                  damping_model=damping_model, **extra)
    d = 1 if k < 12 else 6
    units = []
    for b in range(k // d):
        dofs = labels[b * d:(b + 1) * d]
        part = rng.uniform(0.2, 1.0, (3, d))
        mb = np.diag(rng.uniform(0.5, 2.0, d)) + 0.05
        units.append(EquipmentUnit(f"U{b}", dofs, rng.uniform(80, 900, 3), np.full(3, 0.025), part, mb))
    system = CoupledSystem(car, tuple(units), Excitation.base(FlatSpectrum(0.04), "z"))
    if batch:
        fs = car.natural_frequency_hz * rng.uniform(0.95, 1.05, (batch, n_modes))
        system = replace(system, carrier=replace(car, natural_frequency_hz=fs))
    return system


def rel_diff(a, b):
    return float(np.max(np.abs(a - b) / np.max(np.abs(b), axis=-2, keepdims=True)))


def both(system, **kw):
    kw = dict(include_free=True, include_modal=True, check_truncation=False, use_compiled=False) | kw
    return solve(system, F, solve_space="modal", **kw), solve(system, F, solve_space="interface", **kw)


@pytest.mark.parametrize("k", [8, 48])
def test_modal_form_equals_interface_form_without_residual(k):
    wood, direct = both(plate_system(k))
    assert rel_diff(wood.psd, direct.psd) < 1e-10


def test_modal_form_with_a_low_rank_residual():
    system = plate_system(48, residual=5)
    u, s = residual_factors(system.carrier.residual_compliance())
    assert u.shape == (48, 5) and s.shape == (5,)  # five truncated modes: rank 5
    wood, direct = both(system, keep_transfer=True)
    assert rel_diff(wood.psd, direct.psd) < 1e-10
    assert np.max(np.abs(wood.h_force - direct.h_force)) < 1e-10 * np.max(np.abs(direct.h_force))


def test_modal_form_with_the_full_residual_and_the_damped_residual():
    # the plate's static residual is full rank: N = 21 + 48, still the same numbers
    system = replace(plate_system(48, residual="full", damping_model="hysteretic"), damped_residual=True)
    wood, direct = both(system)
    assert rel_diff(wood.psd, direct.psd) < 1e-10


def test_modal_form_batched_and_metop():
    wood, direct = both(plate_system(48, batch=3))
    assert wood.psd.shape == (3, F.size, direct.psd.shape[-1])
    assert rel_diff(wood.psd, direct.psd) < 1e-10
    # the MetOp case (k = 8, residual full rank 8): modal form forced, same numbers
    wood, direct = both(metop_like_system())
    assert rel_diff(wood.psd, direct.psd) < 1e-10


def test_automatic_choice():
    # MetOp: k = 8 < 21 modes: interface (also the compiled kernel's path, shipped numbers)
    assert choose_solve_space(8, 21 + 8, [[i] for i in range(8)]) == "interface"
    assert _modal_residual(metop_like_system(), metop_like_system().carrier.residual_compliance(), None) is None
    # k = 192, 21 modes, no residual: modal; per-frequency counts (k^2 n + k^2 d + k^3/3 vs k N d + N^2 k + N^3/3)
    blocks = [list(range(6 * b, 6 * b + 6)) for b in range(32)]
    c = solve_space_costs(192, 21, blocks)
    assert c["interface"] == pytest.approx(192**2 * 21 + 192**2 * 6 + 192**3 / 3)
    assert c["modal"] == pytest.approx(192 * 21 * 6 + 21**2 * 192 + 21**3 / 3)
    assert choose_solve_space(192, 21, blocks) == "modal"
    # a full-rank residual makes N = 21 + 48 > 48: interface
    full = plate_system(48, residual="full")
    assert _modal_residual(full, full.carrier.residual_compliance(), None) is None
    low = plate_system(48, residual=5)
    u, s = _modal_residual(low, low.carrier.residual_compliance(), None)
    assert u.shape[-1] == 5
    # automatic solve == forced interface solve (the automatic one took the modal form here)
    auto = solve(low, F, check_truncation=False)
    direct = solve(low, F, check_truncation=False, solve_space="interface", use_compiled=False)
    assert rel_diff(auto.psd, direct.psd) < 1e-10


def test_bad_solve_space():
    with pytest.raises(InputError, match="solve_space"):
        solve(metop_like_system(), F, solve_space="woodbury")
