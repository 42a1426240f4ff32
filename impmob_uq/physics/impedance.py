"""Equipment apparent mass (Eq. 16) and the modal transmissibility of Eq. (2).

The impedance of Eq. (15) is ``Z_e = j omega M~``; the solver works with the apparent mass M~
itself (accelerance form, see :mod:`~impmob_uq.physics.coupling`), and the block-diagonal
assembly of Eq. (17) is never formed (:func:`~impmob_uq.physics.coupling.block_left_multiply`).

Shapes: ``omega`` (n_freq,) or per sample (*b, n_freq) [rad/s]; unit arrays may carry leading batch axes.
"""

import numpy as np


def modal_transmissibility(omega, natural_frequency_hz, damping_ratio):
    """Base-to-mass absolute transmissibility of each mode, Eq. (2) [-].

    ``T_n = (omega_n^2 + 2 j xi_n omega_n omega) / (omega_n^2 - omega^2 + 2 j xi_n omega_n omega)``;
    shape (*b, n_freq, n_modes).
    """
    wn = 2.0 * np.pi * np.asarray(natural_frequency_hz, dtype=float)[..., None, :]
    xi = np.asarray(damping_ratio, dtype=float)[..., None, :]
    w = np.asarray(omega, dtype=float)[..., :, None]
    num = wn**2 + 2j * xi * wn * w
    return num / (num - w**2)


def apparent_mass(omega, natural_frequency_hz, damping_ratio, participation, residual_mass,
                  boundary_stiffness=None):
    """Apparent mass of a hard-mounted unit, Eq. (16) [kg].

    ``M~ = m_B + sum_n L_n^T L_n T_n(omega)`` with ``T_n`` of Eq. (2).

    With a boundary stiffness K_bb (a Craig-Bampton unit on several boundary points, whose
    constraint modes are not all rigid-body modes): ``M~ = m_B + sum_n L_n^T L_n T_n - K_bb /
    omega^2``. It is the condensation of the Craig-Bampton equations
    ``[M_bb L^T; L I] [a_b; q''] + [K_bb 0; 0 Omega^2] [u_b; q] (+ modal damping on q) = [F_b; 0]``
    onto the boundary, with ``m_B = M_bb - sum_n L_n^T L_n`` and ``T_n = 1 + omega^2 / (omega_n^2
    - omega^2 + 2 j xi_n omega_n omega)``.

    Parameters
    ----------
    omega : (n_freq,) [rad/s]
    natural_frequency_hz : (*b, n_modes) [Hz]
    damping_ratio : (*b, n_modes) [-]
    participation : (*b, n_modes, d) [kg^1/2]
    residual_mass : (*b, d, d) [kg]
    boundary_stiffness : (*b, d, d) [N/m, N, N m/rad] or None

    Returns
    -------
    (*b, n_freq, d, d) complex
    """
    t = modal_transmissibility(omega, natural_frequency_hz, damping_ratio)
    ln = np.asarray(participation, dtype=float)
    mt = np.einsum("...fn,...ni,...nj->...fij", t, ln, ln, optimize=True)
    out = mt + np.asarray(residual_mass, dtype=float)[..., None, :, :]
    if boundary_stiffness is not None:
        w2 = np.asarray(omega, dtype=float) ** 2
        out = out - np.asarray(boundary_stiffness, dtype=float)[..., None, :, :] / w2[..., :, None, None]
    return out
