"""Carrier modal mobility (Eq. 13), static residual (Eq. 20) and free interface motion (Eqs. 21-22).

Shapes: ``omega`` is (n_freq,) [rad/s], or (*b, n_freq) for per-sample frequencies (one row per
sample of a batch, :func:`impmob_uq.solver.solve` with a 2-D grid); modal arrays may carry leading
batch axes ``(*b, ...)``; results are ``(*b, n_freq, ...)``.
"""

import numpy as np


def modal_receptance(omega, natural_frequency_hz, damping, damping_model="viscous"):
    """Modal receptance h_n = 1 / (omega_n^2 - omega^2 + j D_n) [1/(rad/s)^2 per unit modal mass].

    Eq. (13) without its j*omega factor: ``Ybar_f = j omega h``. Viscous: D_n = 2 xi_n omega_n omega;
    hysteretic (the remark after Eq. 13): D_n = zeta_n omega_n^2.

    Parameters
    ----------
    omega : (n_freq,) [rad/s]
    natural_frequency_hz : (*b, n_modes) [Hz]
    damping : (*b, n_modes) [-] viscous ratio xi_n or loss factor zeta_n
    damping_model : {"viscous", "hysteretic"}

    Returns
    -------
    (*b, n_freq, n_modes) complex
    """
    wn = 2.0 * np.pi * np.asarray(natural_frequency_hz, dtype=float)[..., None, :]
    d = np.asarray(damping, dtype=float)[..., None, :]
    w = np.asarray(omega, dtype=float)[..., :, None]
    if damping_model == "viscous":
        imag = 2.0 * d * wn * w
    elif damping_model == "hysteretic":
        imag = d * wn**2 + 0.0 * w
    else:
        raise ValueError(f"damping_model: {damping_model!r}; expected 'viscous' or 'hysteretic'")
    return 1.0 / ((wn**2 - w**2) + 1j * imag)


def static_residual(static_compliance, mode_shapes, natural_frequency_hz):
    """Residual static compliance G_res of Eq. (20) [m/N].

    ``G_res = G_I/F - sum_n phi_n phi_n^T / omega_n^2`` over the retained (mass-normalized) modes.

    Parameters
    ----------
    static_compliance : (*b, n_dof, n_dof) [m/N]
    mode_shapes : (*b, n_modes, n_dof) [kg^-1/2]
    natural_frequency_hz : (*b, n_modes) [Hz]
    """
    wn2 = (2.0 * np.pi * np.asarray(natural_frequency_hz, dtype=float)) ** 2
    phi = np.asarray(mode_shapes, dtype=float)
    retained = np.einsum("...ni,...n,...nj->...ij", phi, 1.0 / wn2, phi)
    return np.asarray(static_compliance, dtype=float) - retained


def residual_damping_factor(omega, damping_model, damping, stiffness_damping_beta_s=None):
    """Factor r on the residual compliance of the truncated modes, ``G_res r`` (beyond the paper).

    Eq. (20)'s ``G_res`` is the *undamped* static compliance of the truncated modes; with their
    damping, a mode far above omega has the quasi-static compliance ``phi phi^T / (omega_n^2 d)``:

    * hysteretic (stiffness k (1 + j eta)): ``r = 1 / (1 + j eta)``, eta the mean loss factor
      of the retained modes (the truncated modes' own are unknown);
    * viscous, stiffness-proportional (Rayleigh C = alpha M + beta K, so the truncated modes'
      damping term is omega (alpha + beta omega_n^2)): ``r = 1 / (1 + j omega beta)``, dropping
      alpha omega / omega_n^2 as the residual drops omega^2 / omega_n^2;
    * viscous modal damping without beta: ``None`` (r = 1; the damping term 2 xi omega / omega_n
      of a truncated mode is small).

    Parameters
    ----------
    omega : (n_freq,) [rad/s]
    damping_model : {"viscous", "hysteretic"}
    damping : (*b, n_modes) [-] retained modes' damping (loss factors for hysteretic)
    stiffness_damping_beta_s : float [s] or None

    Returns
    -------
    (*b, n_freq) complex, or None when r = 1
    """
    w = np.asarray(omega, dtype=float)
    if damping_model == "hysteretic":
        eta = np.mean(np.asarray(damping, dtype=float), axis=-1)[..., None]
        return np.broadcast_to(1.0 / (1.0 + 1j * eta), np.broadcast_shapes(eta.shape, w.shape))
    if stiffness_damping_beta_s is not None:
        return 1.0 / (1.0 + 1j * float(stiffness_damping_beta_s) * w)
    return None


def interface_accelerance(omega, receptance, mode_shapes, residual=None, residual_factor=None):
    """Carrier accelerance at the interface DOFs, j omega (Phi_f^T Ybar_f Phi_f + j omega G_res).

    This is j*omega times the carrier interface mobility that Eqs. (18)-(19) multiply by Z_e,
    i.e. acceleration per interface force [(m/s^2)/N]:
    ``A_c = -omega^2 (Phi_f^T diag(h) Phi_f + r G_res)``.

    Parameters
    ----------
    omega : (n_freq,) [rad/s]
    receptance : (*b, n_freq, n_modes) complex, from :func:`modal_receptance`
    mode_shapes : (*b, n_modes, n_dof) [kg^-1/2]
    residual : (*b, n_dof, n_dof) [m/N] or None (Eq. 20; None switches the residual off)
    residual_factor : (*b, n_freq) complex or None
        The damped residual's factor r of :func:`residual_damping_factor` (None: r = 1, Eq. 20).

    Returns
    -------
    (*b, n_freq, n_dof, n_dof) complex
    """
    phi = np.asarray(mode_shapes, dtype=float)
    p = phi.shape[-1]
    w2 = np.asarray(omega, dtype=float) ** 2
    if phi.ndim == 2:
        # one real GEMM per part: h (.., F, n) @ (phi_n phi_n^T) (n, p*p)
        outer = (phi[:, :, None] * phi[:, None, :]).reshape(phi.shape[0], p * p)
        acc = (receptance.real @ outer) + 1j * (receptance.imag @ outer)
        acc = acc.reshape(receptance.shape[:-1] + (p, p))
    else:
        acc = np.einsum("...fn,...ni,...nj->...fij", receptance, phi, phi, optimize=True)
    if residual is not None:
        g = np.asarray(residual, dtype=float)[..., None, :, :]
        acc = acc + (g if residual_factor is None else g * np.asarray(residual_factor)[..., :, None, None])
    return -w2[..., :, None, None] * acc


def free_interface_acceleration(omega, receptance, mode_shapes, participation, rigid_shapes):
    """Interface acceleration of the bare carrier per unit base acceleration, j omega Phi^T Ybar_1 Gamma_0.

    With the generalized forces of Eq. (21) (Gamma_0,r = U0 / (j omega), Gamma_0,f = -L_nr U0) and
    the mobility of Eq. (13): ``A0 = Phi_r^T + omega^2 Phi_f^T diag(h) L_nr`` [-].

    Returns (*b, n_freq, n_dof, n_dir) complex.
    """
    w2 = np.asarray(omega, dtype=float) ** 2
    phi = np.asarray(mode_shapes, dtype=float)
    lnr = np.asarray(participation, dtype=float)
    flex = np.einsum("...ni,...fn,...nr->...fir", phi, receptance, lnr, optimize=True)
    return np.asarray(rigid_shapes, dtype=float).T + w2[..., :, None, None] * flex


def free_interface_acceleration_force(omega, receptance, mode_shapes, force_shapes):
    """Interface acceleration of the bare carrier per unit external force, Eq. (22) [(m/s^2)/N].

    ``j omega Phi_f^T Ybar_f phi(y_ex) = -omega^2 Phi_f^T diag(h) phi(y_ex)``; shape
    (*b, n_freq, n_dof, n_force).
    """
    w2 = np.asarray(omega, dtype=float) ** 2
    flex = np.einsum("...ni,...fn,...nq->...fiq", np.asarray(mode_shapes, float), receptance,
                     np.asarray(force_shapes, float), optimize=True)
    return -w2[..., :, None, None] * flex
