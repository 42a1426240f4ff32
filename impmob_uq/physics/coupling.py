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
