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

    def blocks(self):
        """(M, K, C) over [q (d), eta (n)]."""
        d, n = self.d, len(self.fn)
        Mu = np.zeros((d + n, d + n))
        Ku = np.zeros((d + n, d + n))
        Cu = np.zeros((d + n, d + n))
        Mu[:d, :d] = self.mb + self.L.T @ self.L
        Mu[:d, d:] = self.L.T
        Mu[d:, :d] = self.L
        Mu[d:, d:] = np.eye(n)
        w = 2 * np.pi * self.fn
        Ku[d:, d:] = np.diag(w**2)
        Cu[d:, d:] = np.diag(2 * self.xi * w)
        if self.kbb is not None:
            Ku[:d, :d] = self.kbb
        return Mu, Ku, Cu

    def internal_base(self, q_base):
        return np.zeros(len(self.fn))  # eta: relative coordinates

    def modal(self, a_q, z_int, w):
        nrm = np.linalg.norm(self.L, axis=1)
        return (self.L @ a_q - w**2 * z_int) / nrm


class BoxUnit:
    """A physical unit: a rigid box (point masses ``box_masses`` at ``box_points`` [m]) with
    internal spring-mass-dampers: mass m_i at P_i, guided along the unit vector e_i (it moves with
    the box across e_i), joined to the box by stiffness k_i and damper c_i along e_i. DOFs: the
    box's six rigid-body DOFs about the reference point O (absolute), reduced to ``dofs`` (the
    others held at rest), then each mass's displacement s_i along e_i relative to the box.
    ``b``/``T`` as in :class:`AssembledUnit` (T None: q are carrier DOFs).

    Its mass comes from the kinetic energy of the point masses, ``|G_P q' + e s'|^2`` (no
    parallel-axis formula, no effective masses), its stiffness from the springs ``k s^2``.
    """

    def __init__(self, b, reference, box_points, box_masses, oscillators, dofs=(0, 1, 2, 3, 4, 5), T=None):
        self.b = list(b)
        self.O = np.asarray(reference, dtype=float)
        self.box_points = np.asarray(box_points, dtype=float)
        self.box_masses = np.asarray(box_masses, dtype=float)
        self.osc = [(float(m), np.asarray(p, float), np.asarray(e, float) / np.linalg.norm(e), float(k), float(c))
                    for m, p, e, k, c in oscillators]
        self.sel = list(dofs)
        self.T = None if T is None else np.asarray(T, dtype=float)
        self.d = len(self.sel)

    def _g(self, p):
        """3 x 6: translation of point p per rigid motion (x, y, z, rx, ry, rz) of O: u0 + theta x r."""
        r = np.asarray(p, float) - self.O
        g = np.zeros((3, 6))
        g[:, :3] = np.eye(3)
        g[:, 3:] = -np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
        return g

    def _t(self, e, p):
        return self._g(p).T @ e  # (6,): motion of the box point p along e per box motion

    def blocks(self):
        n = len(self.osc)
        Mu = np.zeros((6 + n, 6 + n))
        Ku = np.zeros((6 + n, 6 + n))
        Cu = np.zeros((6 + n, 6 + n))
        for m, p in zip(self.box_masses, self.box_points):
            Mu[:6, :6] += m * self._g(p).T @ self._g(p)
        for i, (m, p, e, k, c) in enumerate(self.osc):
            v = np.zeros((3, 6 + n))  # the mass's absolute velocity per DOF rates
            v[:, :6] = self._g(p)
            v[:, 6 + i] = e
            Mu += m * v.T @ v
            Ku[6 + i, 6 + i] = k
            Cu[6 + i, 6 + i] = c
        P = np.zeros((6 + n, self.d + n))
        P[self.sel, np.arange(self.d)] = 1.0
        P[6:, self.d:] = np.eye(n)
        return P.T @ Mu @ P, P.T @ Ku @ P, P.T @ Cu @ P

    def internal_base(self, q_base):
        return np.zeros(len(self.osc))  # s: relative to the box

    def modal(self, a_q, z_int, w):
        """Absolute acceleration of each internal mass along its e_i (n,)."""
        return np.array([self._t(e, p)[self.sel] @ a_q for _, p, e, _, _ in self.osc]) - w**2 * z_int

    # the supplier's data: what a unit's effective-mass table and rigid mass would say
    def table(self):
        """(frequency_hz (n,), damping ratio (n,), participation (n, 6) about O)."""
        f = np.array([np.sqrt(k / m) / (2 * np.pi) for m, _, _, k, _ in self.osc])
        xi = np.array([c / (2 * np.sqrt(k * m)) for m, _, _, k, c in self.osc])
        L = np.array([np.sqrt(m) * self._t(e, p) for m, p, e, _, _ in self.osc])
        return f, xi, L

    def mass_properties(self):
        """Total mass, CG and inertia tensor about the CG of box + internal masses, by definition."""
        ms = np.concatenate([self.box_masses, [o[0] for o in self.osc]])
        ps = np.vstack([self.box_points] + [o[1][None] for o in self.osc])
        m = ms.sum()
        cg = (ms[:, None] * ps).sum(axis=0) / m
        d = ps - cg
        J = sum(mi * (di @ di * np.eye(3) - np.outer(di, di)) for mi, di in zip(ms, d))
        return m, cg, J


def direct_solve_units(K, M, C, r, units, f_hz):
    """Direct solve of a carrier (K, M, C, rigid base vector r) with ``units`` (AssembledUnit or
    BoxUnit) attached, under a unit base acceleration along r, in relative coordinates.

    A unit with T is tied to the carrier by elimination: its feet DOFs are not independent, the
    full displacement vector is ``Tr @ y`` with y = [free carrier DOFs, q of the attached units,
    internal DOFs of all units]. Nothing of the impedance/mobility code is used.

    Returns a dict: ``accel`` (F, n_carrier) absolute carrier accelerations; ``force`` (F,
    n_carrier) forces of the carrier on the units at their interface DOFs (zeros elsewhere), from
    the carrier's own equation of motion; per unit ``ref_accel[k]`` (F, d) absolute acceleration of
    its DOFs q, ``ref_force[k]`` (F, d) = T^T F, ``modal[k]`` (F, n_k) modal-mass absolute
    acceleration along L_n / |L_n| (AssembledUnit), or of each internal mass along its
    direction (BoxUnit).
    """
    nc = K.shape[0]
    feet = sorted(i for u in units if u.T is not None for i in u.b)
    free = [i for i in range(nc) if i not in feet]
    blocks = [u.blocks() for u in units]
    nq = sum(u.d for u in units if u.T is not None)
    ne = sum(b[0].shape[0] - u.d for u, b in zip(units, blocks))
    nfull = nc + nq + ne  # [carrier, q of attached units, internal DOFs]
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
    for u, (Mu, Ku, Cu) in zip(units, blocks):
        if u.T is None:
            qd = list(u.b)
        else:
            qd = list(range(q0, q0 + u.d))
            q0 += u.d
            Tr[np.ix_(u.b, [len(free) + j - nc for j in qd])] = u.T
        # the base moves the reference point rigidly: its q for a unit base motion, from the feet
        q_base = r[u.b] if u.T is None else np.linalg.lstsq(u.T, r[u.b], rcond=None)[0]
        R[qd] = q_base
        ni = Mu.shape[0] - u.d
        es = list(range(e0, e0 + ni))
        e0 += ni
        R[es] = u.internal_base(q_base)
        where.append((qd, es))
        ix = qd + es
        assert np.abs(Ku @ R[ix]).max() <= 1e-9 * max(np.abs(Ku).max(), 1e-300), "the base's motion strains the unit"
        Mt[np.ix_(ix, ix)] += Mu
        Kt[np.ix_(ix, ix)] += Ku
        Ct[np.ix_(ix, ix)] += Cu
    Rind = np.linalg.lstsq(Tr, R, rcond=None)[0]
    assert np.allclose(Tr @ Rind, R), "base motion violates the constraints"
    out = {"accel": [], "force": [], "ref_accel": [[] for _ in units], "ref_force": [[] for _ in units],
           "modal": [[] for _ in units]}
    Kr, Mr, Cr = (Tr.T @ X @ Tr for X in (Kt, Mt, Ct))
    rhs = -Mr @ Rind
    for f in f_hz:
        w = 2 * np.pi * f
        y = np.linalg.solve(Kr - w**2 * Mr + 1j * w * Cr, rhs)
        z = Tr @ y
        a = R - w**2 * z  # absolute accelerations of every DOF
        # carrier equation: M_c a_c + (K + j w C) z_c = -(forces of the carrier on the units)
        fc = -(M @ a[:nc] + (K + 1j * w * C) @ z[:nc])
        out["accel"].append(a[:nc])
        out["force"].append(fc)
        for k, (u, (qd, es)) in enumerate(zip(units, where)):
            out["ref_accel"][k].append(a[qd])
            Tt = np.eye(u.d) if u.T is None else u.T
            out["ref_force"][k].append(Tt.T @ fc[u.b])
            if hasattr(u, "modal"):
                out["modal"][k].append(u.modal(a[qd], z[es], w))
    return {k: (np.array(v) if k in ("accel", "force") else [np.array(x) for x in v]) for k, v in out.items()}


def frame_matrices(nodes, elements, *, E=7.0e10, G=2.7e10, A=2.0e-4, Iy=2.0e-9, Iz=3.0e-9, J=4.0e-9, rho=2700.0,
                   up=(0.0, 0.0, 1.0)):
    """3-D Euler-Bernoulli frame: K, M [SI] over six DOFs (x, y, z, rx, ry, rz) per node.

    Each element (i, j): axial EA, torsion GJ, bending EI_y, EI_z in its local axes (x along the
    element, z' in the plane of x and ``up``), consistent mass (translational rho A, torsional
    rho J); standard 12 x 12 matrices rotated to the global axes.
    """
    X = np.asarray(nodes, dtype=float)
    ndof = 6 * len(X)
    K = np.zeros((ndof, ndof))
    M = np.zeros((ndof, ndof))
    for i, j in elements:
        d = X[j] - X[i]
        le = np.linalg.norm(d)
        ex = d / le
        upv = np.asarray(up, float)
        if abs(ex @ upv) > 0.9:
            upv = np.array([0.0, 1.0, 0.0])
        ey = np.cross(upv, ex)
        ey /= np.linalg.norm(ey)
        ez = np.cross(ex, ey)
        lam = np.vstack([ex, ey, ez])
        Tm = np.kron(np.eye(4), lam)
        k = np.zeros((12, 12))
        m = np.zeros((12, 12))
        a, t = E * A / le, G * J / le
        for (p, q), v in (((0, 0), a), ((6, 6), a), ((0, 6), -a), ((3, 3), t), ((9, 9), t), ((3, 9), -t)):
            k[p, q] += v
            if p != q:
                k[q, p] += v
        # bending in the local x-y plane (v, theta_z) and x-z plane (w, theta_y)
        for (v1, r1, v2, r2, EI, s) in ((1, 5, 7, 11, E * Iz, 1.0), (2, 4, 8, 10, E * Iy, -1.0)):
            kb = EI / le**3 * np.array([[12, 6 * le, -12, 6 * le], [6 * le, 4 * le**2, -6 * le, 2 * le**2],
                                        [-12, -6 * le, 12, -6 * le], [6 * le, 2 * le**2, -6 * le, 4 * le**2]])
            mb = rho * A * le / 420 * np.array([[156, 22 * le, 54, -13 * le],
                                                [22 * le, 4 * le**2, 13 * le, -3 * le**2],
                                                [54, 13 * le, 156, -22 * le],
                                                [-13 * le, -3 * le**2, -22 * le, 4 * le**2]])
            sg = np.diag([1.0, s, 1.0, s])  # theta_y = -dw/dx
            idx = [v1, r1, v2, r2]
            k[np.ix_(idx, idx)] += sg @ kb @ sg
            m[np.ix_(idx, idx)] += sg @ mb @ sg
        ma = rho * A * le / 6 * np.array([[2, 1], [1, 2]])
        mt = rho * J * le / 6 * np.array([[2, 1], [1, 2]])
        m[np.ix_([0, 6], [0, 6])] += ma
        m[np.ix_([3, 9], [3, 9])] += mt
        kg, mg = Tm.T @ k @ Tm, Tm.T @ m @ Tm
        ix = list(range(6 * i, 6 * i + 6)) + list(range(6 * j, 6 * j + 6))
        K[np.ix_(ix, ix)] += kg
        M[np.ix_(ix, ix)] += mg
    return K, M


def grillage(nx=5, ny=4, lx=0.8, ly=0.6, **kw):
    """A plane grid of frame members in z = 0 (nodes (i, j) at (i lx/(nx-1), j ly/(ny-1), 0)),
    clamped (all six DOFs) at its four corners. Returns K, M over the free DOFs, the node
    positions, ``dof(node, k)`` -> index into K, and the rigid base vectors for x, y, z (n, 3)."""
    nodes = [(i * lx / (nx - 1), j * ly / (ny - 1), 0.0) for j in range(ny) for i in range(nx)]
    nid = lambda i, j: j * nx + i  # noqa: E731
    elems = [(nid(i, j), nid(i + 1, j)) for j in range(ny) for i in range(nx - 1)]
    elems += [(nid(i, j), nid(i, j + 1)) for j in range(ny - 1) for i in range(nx)]
    K, M = frame_matrices(nodes, elems, **kw)
    corners = [nid(0, 0), nid(nx - 1, 0), nid(0, ny - 1), nid(nx - 1, ny - 1)]
    fixed = [6 * c + k for c in corners for k in range(6)]
    keep = [i for i in range(K.shape[0]) if i not in fixed]
    pos = {i: k for k, i in enumerate(keep)}
    r = np.zeros((len(keep), 3))
    for n in range(len(nodes)):
        for k in range(3):
            if 6 * n + k in pos:
                r[pos[6 * n + k], k] = 1.0
    return K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], np.array(nodes), (lambda node, k: pos[6 * node + k]), r


def modal_carrier(K, M, dofs, r, labels, zeta=0.02, directions=("z",)):
    """Carrier modal data (full modal base) of the FE model (K, M) at the DOF indices ``dofs``:
    mass-normalized shapes, participation factors for the base vectors ``r`` (n, n_dir), static
    compliance at the DOFs (K^-1 from the complete spectral sum, so that the residual of the full
    base is zero to rounding, see tests/test_solver.py), modal damping ``zeta``. Returns (carrier,
    (phi, wn, C)) with C the carrier's modal damping matrix M phi diag(2 zeta wn) phi^T M."""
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


def scattered_metop(n_samples, seed, carrier_spread=0.1, unit_spread=0.15):
    """The MetOp-like system of :func:`impmob_uq.paper_data.metop_like_system` batched over
    ``n_samples``: every carrier frequency times U(1 -+ carrier_spread), then every unit frequency
    times U(1 -+ unit_spread), drawn in that order from ``default_rng(seed)`` (for the kernels'
    twin tests: the numbers are compared between paths, not against a value)."""
    from dataclasses import replace

    from impmob_uq.paper_data import metop_like_system

    s = metop_like_system()
    rng = np.random.default_rng(seed)
    car = s.carrier
    car = replace(car, natural_frequency_hz=car.natural_frequency_hz
                  * rng.uniform(1 - carrier_spread, 1 + carrier_spread, (n_samples, car.n_modes)))
    units = tuple(replace(u, natural_frequency_hz=u.natural_frequency_hz
                          * rng.uniform(1 - unit_spread, 1 + unit_spread, (n_samples, u.n_modes)))
                  for u in s.units)
    return replace(s, carrier=car, units=units)
