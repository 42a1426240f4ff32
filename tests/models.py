"""Reference models for the tests: an Euler-Bernoulli beam FE carrier and Craig-Bampton units.

These are *physical* M, C, K systems assembled and solved directly, independently of the
impedance/mobility code, so they serve as oracles (test oracle 3 of the solver issue).
"""

import numpy as np
import scipy.linalg as sla

from impmob_uq.model import Carrier, EquipmentUnit


def beam_matrices(n_el=12, length=1.2, ei=2.0e3, rho_a=3.0):
    """Clamped-free Euler-Bernoulli beam: DOFs (w, theta) per free node [m, rad]; K [N/m], M [kg]."""
    le = length / n_el
    k = ei / le**3 * np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                               [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
    m = rho_a * le / 420 * np.array([[156, 22 * le, 54, -13 * le], [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                                     [54, 13 * le, 156, -22 * le], [-13 * le, -3 * le**2, -22 * le, 4 * le**2]])
    n = 2 * (n_el + 1)
    K = np.zeros((n, n))
    M = np.zeros((n, n))
    for e in range(n_el):
        s = slice(2 * e, 2 * e + 4)
        K[s, s] += k
        M[s, s] += m
    return K[2:, 2:], M[2:, 2:]  # clamp node 0


def beam_carrier(dofs, n_modes=None, zeta=0.02, with_g=True, **kw):
    """Carrier modal data of the clamped beam at the chosen free DOFs (indices into K)."""
    K, M = beam_matrices(**kw)
    lam, phi = sla.eigh(K, M)
    wn = np.sqrt(lam)
    r = np.zeros(K.shape[0])
    r[0::2] = 1.0  # base translation moves all w DOFs rigidly
    L = phi.T @ M @ r
    n = len(lam) if n_modes is None else n_modes
    G = np.linalg.inv(K)[np.ix_(dofs, dofs)] if with_g else None
    car = Carrier(
        natural_frequency_hz=wn[:n] / (2 * np.pi), damping=np.full(n, zeta),
        mode_shapes=phi[dofs, :n].T, participation=L[:n, None], rigid_shapes=r[dofs][None, :],
        mass_kg=float(r @ M @ r), static_compliance=G,
        dof_labels=[f"d{i}" for i in dofs], direction_labels=["z"],
    )
    return car, (K, M, phi, wn, r)


def direct_solve(K, M, phi, wn, zeta, r, dofs, units, f_hz):
    """Direct solve of the assembled beam + Craig-Bampton units under base acceleration.

    Returns absolute interface acceleration per unit base acceleration at ``dofs`` (F, p),
    interface forces at ``dofs`` (F, p) [N per m/s^2] and each unit's modal-mass absolute
    acceleration along its participation direction (list of (F, n_k)).
    """
    nc = K.shape[0]
    nq = sum(u.n_modes for u in units)
    n = nc + nq
    Mt = np.zeros((n, n)); Kt = np.zeros((n, n)); Ct = np.zeros((n, n))
    Mt[:nc, :nc] = M; Kt[:nc, :nc] = K
    Ct[:nc, :nc] = M @ phi @ np.diag(2 * zeta * wn) @ phi.T @ M  # modal damping of the carrier
    q0 = nc
    qidx = []
    for u in units:
        b = [dofs[list(u.label_to_local)[i]] for i in range(u.n_dof)] if False else u._b
        nm = u.n_modes
        qs = list(range(q0, q0 + nm)); qidx.append(qs); q0 += nm
        L = u.participation
        Mt[np.ix_(b, b)] += u.residual_mass + L.T @ L
        Mt[np.ix_(b, qs)] += L.T
        Mt[np.ix_(qs, b)] += L
        Mt[np.ix_(qs, qs)] += np.eye(nm)
        w = 2 * np.pi * u.natural_frequency_hz
        Kt[np.ix_(qs, qs)] += np.diag(w**2)
        Ct[np.ix_(qs, qs)] += np.diag(2 * u.damping_ratio * w)
    R = np.zeros(n); R[:nc] = r
    acc = []; frc = []; modal = [[] for _ in units]
    for f in f_hz:
        w = 2 * np.pi * f
        x = np.linalg.solve(Kt - w**2 * Mt + 1j * w * Ct, -Mt @ R)
        a_abs = -w**2 * x + R
        acc.append(a_abs[dofs])
        fr = np.zeros(len(dofs), complex)
        for k, u in enumerate(units):
            b = u._b; qs = qidx[k]; L = u.participation
            F_b = (u.residual_mass + L.T @ L) @ a_abs[b] + L.T @ (-w**2 * x[qs])
            for j, bb in enumerate(b):
                fr[dofs.index(bb)] = F_b[j]
            nrm = np.linalg.norm(L, axis=1)
            modal[k].append((L @ a_abs[b]) / nrm + (-w**2 * x[qs]) / nrm)
        frc.append(fr)
    return np.array(acc), np.array(frc), [np.array(m) for m in modal]


def craig_bampton_unit(name, dof_labels, freqs_hz, L, mb, zeta, beam_dofs):
    u = EquipmentUnit(name=name, interface_dofs=dof_labels, natural_frequency_hz=freqs_hz,
                      damping_ratio=np.full(len(freqs_hz), zeta), participation=L, residual_mass=mb)
    object.__setattr__(u, "_b", list(beam_dofs))
    return u


def direct_interface_acceleration(K, M, C, r, dofs, units, f_hz):
    """Absolute interface acceleration per unit base acceleration (F, p) of the carrier (K, M, C)
    with the Craig-Bampton ``units`` attached, by a direct solve of the assembled system.

    ``K`` may be complex (hysteretic: K (1 + j eta)); ``C`` is the carrier's viscous damping
    matrix (e.g. Rayleigh alpha M + beta K, or zeros); the units carry their own modal dampers.
    The relative formulation: (K - w^2 M + j w C) z = -M R, absolute acceleration R - w^2 z.
    """
    nc = K.shape[0]
    nq = sum(u.n_modes for u in units)
    Mt = np.zeros((nc + nq,) * 2)
    Kt = np.zeros((nc + nq,) * 2, complex)
    Ct = np.zeros((nc + nq,) * 2)
    Mt[:nc, :nc], Kt[:nc, :nc], Ct[:nc, :nc] = M, K, C
    q0 = nc
    for u in units:
        b, qs, L = u._b, list(range(q0, q0 + u.n_modes)), u.participation
        q0 += u.n_modes
        Mt[np.ix_(b, b)] += u.residual_mass + L.T @ L
        Mt[np.ix_(b, qs)] += L.T
        Mt[np.ix_(qs, b)] += L
        Mt[np.ix_(qs, qs)] += np.eye(u.n_modes)
        w = 2 * np.pi * u.natural_frequency_hz
        Kt[np.ix_(qs, qs)] += np.diag(w**2)
        Ct[np.ix_(qs, qs)] += np.diag(2 * u.damping_ratio * w)
    R = np.zeros(nc + nq)
    R[:nc] = r
    out = []
    for f in f_hz:
        w = 2 * np.pi * f
        z = np.linalg.solve(Kt - w**2 * Mt + 1j * w * Ct, -Mt @ R)
        out.append((R - w**2 * z)[dofs])
    return np.array(out)


# --------------------------------------------------------------------------- units on feet
class AssembledUnit:
    """A unit for :func:`direct_solve_units`, in Craig-Bampton form on its own DOFs q (d):
    mass [[m_B + L^T L, L^T], [L, I]] on (q, eta), stiffness diag(omega_n^2) on eta (and K_bb on q),
    damping diag(2 xi_n omega_n) on eta. ``b``: the carrier DOF indices of its k interface DOFs;
    ``T`` (k, d): carrier interface motion = T q (None: T = I, q are the carrier DOFs)."""

    def __init__(self, b, L, mb, fn_hz, xi, T=None, kbb=None):
        self.b = list(b)
        self.L = np.atleast_2d(np.asarray(L, dtype=float))
        self.mb = np.atleast_2d(np.asarray(mb, dtype=float))
        self.fn = np.atleast_1d(np.asarray(fn_hz, dtype=float))
        self.xi = np.broadcast_to(np.asarray(xi, dtype=float), self.fn.shape)
        self.T = None if T is None else np.asarray(T, dtype=float)
        self.kbb = None if kbb is None else np.asarray(kbb, dtype=float)
        self.d = self.mb.shape[0]


def direct_solve_units(K, M, C, r, units, f_hz):
    """Direct solve of a carrier (K, M, C, rigid base vector r) with ``units`` (AssembledUnit)
    attached, under a unit base acceleration along r, in relative coordinates.

    A unit with T is tied to the carrier by elimination: its feet DOFs are not independent, the
    full displacement vector is ``Tr @ y`` with y = [free carrier DOFs, q of the attached units,
    modal DOFs of all units]. Nothing of the impedance/mobility code is used.

    Returns a dict: ``accel`` (F, n_carrier) absolute carrier accelerations; ``force`` (F,
    n_carrier) forces of the carrier on the units at their interface DOFs (zeros elsewhere), from
    the carrier's own equation of motion; per unit ``ref_accel[k]`` (F, d) absolute acceleration of
    its DOFs q, ``ref_force[k]`` (F, d) = T^T F, ``modal[k]`` (F, n_k) modal-mass absolute
    acceleration along L_n / |L_n|.
    """
    nc = K.shape[0]
    feet = sorted(i for u in units if u.T is not None for i in u.b)
    free = [i for i in range(nc) if i not in feet]
    nq = sum(u.d for u in units if u.T is not None)
    ne = sum(len(u.fn) for u in units)
    nfull = nc + nq + ne  # [carrier, q of attached units, eta]
    nind = len(free) + nq + ne
    Tr = np.zeros((nfull, nind))
    Tr[free, np.arange(len(free))] = 1.0
    Tr[nc:, len(free):] = np.eye(nq + ne)
    Mt = np.zeros((nfull, nfull))
    Kt = np.zeros((nfull, nfull), complex)
    Ct = np.zeros((nfull, nfull))
    Mt[:nc, :nc], Kt[:nc, :nc], Ct[:nc, :nc] = M, K, C
    R = np.zeros(nfull)
    R[:nc] = r
    q0, e0 = nc, nc + nq
    where = []
    for u in units:
        if u.T is None:
            qd = list(u.b)
        else:
            qd = list(range(q0, q0 + u.d))
            q0 += u.d
            Tr[np.ix_(u.b, [len(free) + j - nc for j in qd])] = u.T
            # the base moves the reference point rigidly: its q for a unit base motion, from the feet
            R[qd] = np.linalg.lstsq(u.T, r[u.b], rcond=None)[0]
        es = list(range(e0, e0 + len(u.fn)))
        e0 += len(u.fn)
        where.append((qd, es))
        Mt[np.ix_(qd, qd)] += u.mb + u.L.T @ u.L
        Mt[np.ix_(qd, es)] += u.L.T
        Mt[np.ix_(es, qd)] += u.L
        Mt[np.ix_(es, es)] += np.eye(len(u.fn))
        w = 2 * np.pi * u.fn
        Kt[np.ix_(es, es)] += np.diag(w**2)
        Ct[np.ix_(es, es)] += np.diag(2 * u.xi * w)
        if u.kbb is not None:
            Kt[np.ix_(qd, qd)] += u.kbb
    assert np.allclose(Tr @ np.linalg.lstsq(Tr, R, rcond=None)[0], R), "base motion violates the constraints"
    Rind = np.linalg.lstsq(Tr, R, rcond=None)[0]
    out = {"accel": [], "force": [], "ref_accel": [[] for _ in units], "ref_force": [[] for _ in units],
           "modal": [[] for _ in units]}
    for f in f_hz:
        w = 2 * np.pi * f
        D = Kt - w**2 * Mt + 1j * w * Ct
        y = np.linalg.solve(Tr.T @ D @ Tr, -Tr.T @ Mt @ Tr @ Rind)
        z = Tr @ y
        a = R - w**2 * z  # absolute accelerations of every DOF
        zc = z[:nc]
        # carrier equation: M_c a_c + (K + j w C) z_c = -(forces of the carrier on the units)
        fc = -(M @ a[:nc] + (K + 1j * w * C) @ zc)
        out["accel"].append(a[:nc])
        out["force"].append(fc)
        for k, (u, (qd, es)) in enumerate(zip(units, where)):
            out["ref_accel"][k].append(a[qd])
            Tt = np.eye(u.d) if u.T is None else u.T
            out["ref_force"][k].append(Tt.T @ fc[u.b])
            nrm = np.linalg.norm(u.L, axis=1)
            out["modal"][k].append((u.L @ a[qd] - w**2 * z[es]) / nrm)
    return {k: (np.array(v) if k in ("accel", "force") else [np.array(x) for x in v]) for k, v in out.items()}


def modal_carrier(K, M, dofs, r, labels, zeta=0.02, directions=("z",), rigid=None):
    """Carrier modal data (full modal base) of the FE model (K, M) at the DOF indices ``dofs``:
    mass-normalized shapes, participation factors for the base vectors ``r`` (n, n_dir), static
    compliance at the DOFs (K^-1 from the complete spectral sum, so that the residual of the full
    base is zero to rounding, see tests/test_solver.py), modal damping ``zeta``. Returns (carrier, (phi, wn, C)) with C the
    carrier's modal damping matrix M phi diag(2 zeta wn) phi^T M."""
    lam, phi = sla.eigh(K, M)
    wn = np.sqrt(lam)
    r = np.asarray(r, dtype=float).reshape(K.shape[0], -1)
    L = phi.T @ M @ r
    G = ((phi / wn**2) @ phi.T)[np.ix_(dofs, dofs)]  # K^-1 by its spectral sum: G_res = 0 to rounding
    car = Carrier(natural_frequency_hz=wn / (2 * np.pi), damping=np.full(len(wn), zeta), mode_shapes=phi[dofs, :].T,
                  participation=L, rigid_shapes=r[dofs].T, mass_kg=float(max(r[:, j] @ M @ r[:, j]
                                                                             for j in range(r.shape[1]))),
                  static_compliance=G, dof_labels=list(labels), direction_labels=list(directions))
    C = M @ phi @ np.diag(2 * zeta * wn) @ phi.T @ M
    return car, (phi, wn, C)
