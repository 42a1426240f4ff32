"""Coupled transfer functions H_FU, H_UU, H_FF, H_UF of Eqs. (25)-(28), and their constrained form
for units attached through a rigid-body transformation (units on several feet).

Written in accelerance form, which gives the same numbers as the paper's mobility form:
``Z_e (Phi_f^T Ybar_f Phi_f + j omega G_res) = M~ A_c`` with ``Z_e = j omega M~`` (Eq. 15) and
``A_c`` from :func:`impmob_uq.physics.mobility.interface_accelerance`, and
``Z_e Phi^T Ybar_1 Gamma = M~ A0`` with ``A0`` the free interface acceleration.
"""

import numpy as np

from .linalg import solve_stack


def block_left_multiply(blocks, dof_indices, x, n_dof):
    """``M~ @ x`` for the block-diagonal M~ of Eq. (17), without forming it.

    Parameters
    ----------
    blocks : sequence of (*b, n_freq, d_k, d_k) complex (unit apparent masses)
    dof_indices : sequence of int sequences (carrier DOF index of each block row)
    x : (*b, n_freq, n_dof, m) complex
    n_dof : int

    Returns (*b, n_freq, n_dof, m); rows of DOFs without a unit are zero.
    """
    lead = np.broadcast_shapes(x.shape[:-2], *[b.shape[:-2] for b in blocks])
    out = np.zeros(lead + (n_dof, x.shape[-1]), dtype=complex)
    for blk, idx in zip(blocks, dof_indices):
        ix = np.asarray(idx)
        if len(ix) == 1:
            out[..., ix, :] = blk[..., 0:1, 0:1] * x[..., ix, :]
        else:
            out[..., ix, :] = blk @ x[..., ix, :]
    return out


def transfer_functions(apparent_mass_blocks, dof_indices, accelerance, free_acceleration):
    """Coupled interface force and acceleration per unit source, Eqs. (25)-(28).

    Solves ``(I + M~ A_c) H_F = M~ A0`` and forms ``H_U = A0 - A_c H_F``, where the columns of
    ``A0`` are base directions (Eqs. 25, 27) and/or external forces (Eqs. 26, 28).

    Parameters
    ----------
    apparent_mass_blocks : sequence of (*b, n_freq, d_k, d_k) complex [kg] (Eq. 16)
    dof_indices : sequence of int sequences
    accelerance : (*b, n_freq, n_dof, n_dof) complex [(m/s^2)/N]
    free_acceleration : (*b, n_freq, n_dof, n_src) complex [-] per base acceleration or
        [(m/s^2)/N] per external force

    Returns
    -------
    h_force : (*b, n_freq, n_dof, n_src) complex [N/(m/s^2)] or [N/N]
    h_accel : (*b, n_freq, n_dof, n_src) complex [-] or [(m/s^2)/N]
    """
    p = accelerance.shape[-1]
    ma = block_left_multiply(apparent_mass_blocks, dof_indices, accelerance, p)
    ma[..., np.arange(p), np.arange(p)] += 1.0
    rhs = block_left_multiply(apparent_mass_blocks, dof_indices, free_acceleration, p)
    h_force = solve_stack(ma, rhs)
    h_accel = free_acceleration - accelerance @ h_force
    return h_force, h_accel


def constrained_transfer_functions(apparent_mass_blocks, dof_indices, attachments, accelerance, free_acceleration):
    """Coupled interface forces and accelerations with units attached through T (beyond the paper).

    A unit k on several feet (a rigid base) has its own DOFs q_k (its reference point's motion,
    d_k of them); its k_k interface DOFs move as ``a_k = T_k q_k`` (rigid-body transformation) and
    the feet forces F_k (carrier on unit) have the resultant ``T_k^T F_k = M~_k q_k`` (virtual work,
    Eq. 16 in the unit's DOFs). With the carrier's ``a = A0 - A_c F`` (Eqs. 18-22), the unknowns
    (F of every unit DOF, q of every attached unit) solve the saddle-point system

    * plain unit (T = None, Eqs. 25-28): ``F_k + M~_k (A_c F)_k = M~_k A0_k``,
    * attached unit: ``(A_c F)_k + T_k q_k = A0_k`` and ``T_k^T F_k - M~_k q_k = 0``,

    of size (sum of interface DOFs + sum of the attached units' d_k), which needs no inverse of
    A_c or of M~. With T = I it has the solution of :func:`transfer_functions`. The rows of
    ``T^T F - M~ q = 0`` are divided by max |M~_k| (the same solution, balanced pivots).

    Parameters
    ----------
    apparent_mass_blocks : sequence of (*b, n_freq, d_k, d_k) complex [kg]
    dof_indices : sequence of int sequences (carrier DOF of each interface DOF of unit k)
    attachments : sequence of (k_k, d_k) arrays or None
    accelerance : (*b, n_freq, n_dof, n_dof) complex [(m/s^2)/N]
    free_acceleration : (*b, n_freq, n_dof, n_src) complex

    Returns
    -------
    h_force, h_accel : (*b, n_freq, n_dof, n_src) complex (carrier interface forces and accelerations)
    h_unit : list of (*b, n_freq, d_k, n_src) complex, the unit-DOF motion of each unit (q_k for an
        attached unit, its interface accelerations for a plain one)
    """
    p = accelerance.shape[-1]
    if all(t is None for t in attachments):
        h_force, h_accel = transfer_functions(apparent_mass_blocks, dof_indices, accelerance, free_acceleration)
        return h_force, h_accel, [h_accel[..., np.asarray(ix), :] for ix in dof_indices]
    cat = np.concatenate([np.asarray(ix, dtype=np.int64) for ix in dof_indices])
    m = cat.size
    d_att = [0 if t is None else np.shape(t)[1] for t in attachments]
    n = m + sum(d_att)
    n_src = free_acceleration.shape[-1]
    lead = np.broadcast_shapes(accelerance.shape[:-2], free_acceleration.shape[:-2],
                               *[b.shape[:-2] for b in apparent_mass_blocks])
    ac = accelerance[..., cat[:, None], cat[None, :]]  # (*b, F, m, m)
    a0 = free_acceleration[..., cat, :]  # (*b, F, m, s)
    kk = np.zeros(lead + (n, n), dtype=complex)
    rr = np.zeros(lead + (n, n_src), dtype=complex)
    r0, q0 = 0, m
    q_rows = []
    for blk, ix, t in zip(apparent_mass_blocks, dof_indices, attachments):
        rs = slice(r0, r0 + len(ix))
        if t is None:
            kk[..., rs, :m] = blk @ ac[..., rs, :]
            kk[..., rs, rs] += np.eye(len(ix))
            rr[..., rs, :] = blk @ a0[..., rs, :]
            q_rows.append(None)
        else:
            t = np.asarray(t, dtype=float)
            qs = slice(q0, q0 + t.shape[1])
            kk[..., rs, :m] = ac[..., rs, :]
            kk[..., rs, qs] = t
            rr[..., rs, :] = a0[..., rs, :]
            scale = np.max(np.abs(blk), axis=(-2, -1), keepdims=True)
            scale = np.where(scale > 0, scale, 1.0)
            kk[..., qs, rs] = t.T / scale
            kk[..., qs, qs] = -blk / scale
            q_rows.append(qs)
            q0 = qs.stop
        r0 = rs.stop
    x = solve_stack(kk, rr)
    h_force = np.zeros(lead + (p, n_src), dtype=complex)
    h_force[..., cat, :] = x[..., :m, :]
    h_accel = free_acceleration - accelerance @ h_force
    h_unit = [h_accel[..., np.asarray(ix), :] if qs is None else x[..., qs, :] for ix, qs in zip(dof_indices, q_rows)]
    return h_force, h_accel, h_unit


# --------------------------------------------------------------------------- modal-space solve
#: eigenvalues of G_res below this fraction of its largest |eigenvalue| are dropped from its
#: factorisation (their share of A_c is below this times the residual's own share)
RESIDUAL_RANK_RTOL = 1e-13


def residual_factors(g_res, rtol: float = RESIDUAL_RANK_RTOL):
    """Rank-revealing factorisation of the static residual, ``G_res ~ U diag(s) U^T``.

    Eigen-decomposition of the symmetric ``G_res`` (once per solve); the eigenpairs with
    ``|s| > rtol max|s|`` are kept, the same count r for every sample of a batch (the largest
    count; a padded pair of a sample with fewer gets ``U = 0``, contributing nothing).

    Parameters
    ----------
    g_res : (*b, k, k) real [m/N] or None
    rtol : float

    Returns
    -------
    u : (*b, k, r) real, s : (*b, r) real (r = 0 for None or an all-zero residual)
    """
    if g_res is None:
        return None, None
    g = np.asarray(g_res, dtype=float)
    lam, vec = np.linalg.eigh(0.5 * (g + np.swapaxes(g, -1, -2)))
    big = np.max(np.abs(lam), axis=-1, keepdims=True)
    keep = np.abs(lam) > rtol * big
    r = int(np.max(np.count_nonzero(keep, axis=-1))) if keep.size else 0
    order = np.argsort(-np.abs(lam), axis=-1, kind="stable")[..., :r]  # largest |s| first
    s = np.take_along_axis(lam, order, axis=-1)
    u = np.take_along_axis(vec, order[..., None, :], axis=-1)
    kept = np.take_along_axis(keep, order, axis=-1)
    u = np.where(kept[..., None, :], u, 0.0)
    s = np.where(kept, s, 1.0)  # padded: U = 0, any s
    return u, s


def solve_space_costs(n_dof: int, n_modal: int, block_sizes) -> dict[str, float]:
    """Operation counts per frequency of the two forms of the coupled solve (multiply-adds).

    * ``"interface"``: form A_c (k x k from n modal terms) and solve the k x k system
      ``(I + M~ A_c) H_F = M~ A0``: ``k^2 n + k^2 d + k^3 / 3``;
    * ``"modal"``: Woodbury in the carrier's modal space of size N (modes + residual rank):
      ``M~ V^T``, ``V M~ V^T`` and an N x N solve: ``k N d + N^2 k + N^3 / 3``,

    with d the mean unit block size. :func:`choose_solve_space` takes the smaller.
    """
    k = float(n_dof)
    nn = float(n_modal)
    sizes = [len(b) for b in block_sizes] or [1]
    d = float(sum(x * x for x in sizes)) / max(1.0, float(sum(sizes)))  # mean block width per row
    return {"interface": k * k * nn + k * k * d + k**3 / 3.0, "modal": k * nn * d + nn * nn * k + nn**3 / 3.0}


def choose_solve_space(n_dof: int, n_modal: int, block_sizes) -> str:
    """``"modal"`` when the Woodbury form costs less than the interface form, else ``"interface"``."""
    c = solve_space_costs(n_dof, n_modal, block_sizes)
    return "modal" if c["modal"] < c["interface"] else "interface"


def woodbury_transfer_functions(omega, receptance, mode_shapes, apparent_mass_blocks, dof_indices,
                                free_acceleration, residual_u=None, residual_s=None, residual_factor=None):
    """The coupled transfer functions of :func:`transfer_functions` solved in the carrier's modal space.

    With ``A_c = V^T diag(c) V``, ``V = [Phi_f; U^T]`` (N x k: the n mode shapes and the r
    residual vectors of :func:`residual_factors`) and ``c = -omega^2 [h_n, r s_j]``, the
    Woodbury identity turns ``(I + M~ A_c) H_F = M~ A0`` (k x k) into

    ``H_F = Y - (M~ V^T) (diag(1/c) + V M~ V^T)^{-1} V Y``,  ``Y = M~ A0``

    (one N x N solve per frequency), and ``H_U = A0 - V^T (c * (V H_F))`` without forming A_c.
    The same numbers as the interface form (rounding aside); cheaper when N << k.

    Parameters
    ----------
    omega : (n_freq,) [rad/s]
    receptance : (*b, n_freq, n) complex (Eq. 13 without j omega)
    mode_shapes : (*b, n, k) [kg^-1/2]
    apparent_mass_blocks, dof_indices : as :func:`transfer_functions`
    free_acceleration : (*b, n_freq, k, n_src) complex
    residual_u, residual_s : (*b, k, r), (*b, r) or None (no residual)
    residual_factor : (*b, n_freq) complex or None (the damped residual's r; None: 1)

    Returns
    -------
    h_force, h_accel : (*b, n_freq, k, n_src) complex
    """
    w2 = np.asarray(omega, dtype=float) ** 2
    phi = np.asarray(mode_shapes, dtype=float)
    k = phi.shape[-1]
    c = -w2[..., :, None] * np.asarray(receptance)  # (*b, F, n)
    v = phi
    if residual_u is not None and np.shape(residual_u)[-1] > 0:
        ut = np.swapaxes(np.asarray(residual_u, dtype=float), -1, -2)  # (*b, r, k)
        lead_v = np.broadcast_shapes(phi.shape[:-2], ut.shape[:-2])
        v = np.concatenate([np.broadcast_to(phi, lead_v + phi.shape[-2:]),
                            np.broadcast_to(ut, lead_v + ut.shape[-2:])], axis=-2)
        cs = -w2[..., :, None] * np.asarray(residual_s, dtype=float)[..., None, :]  # (*b, F, r)
        if residual_factor is not None:
            cs = cs * np.asarray(residual_factor)[..., :, None]
        lead_c = np.broadcast_shapes(c.shape[:-1], cs.shape[:-1])
        c = np.concatenate([np.broadcast_to(c, lead_c + c.shape[-1:]), np.broadcast_to(cs, lead_c + cs.shape[-1:])],
                           axis=-1)
    vt = np.swapaxes(v, -1, -2)[..., None, :, :]  # (*b, 1, k, N)
    mv = block_left_multiply(apparent_mass_blocks, dof_indices, np.broadcast_to(vt, vt.shape[:-3] + (w2.shape[-1],)
                                                                                 + vt.shape[-2:]), k)  # M~ V^T
    y = block_left_multiply(apparent_mass_blocks, dof_indices, free_acceleration, k)  # M~ A0
    v_f = v[..., None, :, :]  # (*b, 1, N, k)
    inner = v_f @ mv  # (*b, F, N, N)
    nn = inner.shape[-1]
    lead = np.broadcast_shapes(inner.shape[:-2], c.shape[:-1])
    if inner.shape[:-2] != lead:
        inner = np.broadcast_to(inner, lead + (nn, nn)).copy()
    inner[..., np.arange(nn), np.arange(nn)] += 1.0 / c
    h_force = y - mv @ solve_stack(inner, v_f @ y)
    h_accel = free_acceleration - np.swapaxes(v_f, -1, -2) @ (c[..., :, None] * (v_f @ h_force))
    return h_force, h_accel
