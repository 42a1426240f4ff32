"""Compiled, fused evaluation of Eqs. (13)-(28) per (sample, frequency) with numba (extra ``fast``).

The numpy path (:mod:`~impmob_uq.physics.mobility`, :mod:`~impmob_uq.physics.coupling`) builds
``(n_samples, n_freq, n_dof, n_dof)`` complex intermediates and is limited by memory traffic.
This kernel keeps each frequency's small matrices in registers/L1:

1. modal receptances h_n (Eq. 13 without j omega), viscous or hysteretic;
2. carrier accelerance ``A_c = -omega^2 (sum_n h_n phi_n phi_n^T + r G_res)`` (Eqs. 18-20; r is
   the damped residual's factor, 1 for Eq. 20);
3. free interface acceleration ``A0 = R + omega^2 sum_n h_n Q_n`` (Eqs. 21-22);
4. unit apparent masses (Eq. 16) and ``(I + M~ A_c) H_F = M~ A0`` with the block-diagonal
   M~ of Eq. (17), solved by LU with partial pivoting; ``H_U = A0 - A_c H_F`` (Eqs. 25-28);
5. the modal-mass absolute accelerations ``T_n (L_n . U1) / |L_n|`` (Eq. 2 on the coupled motion).

Two kernels: ``_kernel`` (general block-diagonal M~, LU with partial pivoting per frequency) and
``_kernel_sym`` for the common case where every DOF carries one 1-DOF unit: it solves the
equivalent complex-symmetric ``(M~^-1 + A_c) H_F = A0`` by elimination vectorized over blocks of
frequencies, redoing any frequency with a weak pivot by ``_kernel``, and can write the output
auto-PSDs (Eqs. 29-30) directly. The modal sums over all frequencies of one sample are one BLAS
product (numba's ``np.dot``; in ``_kernel_sym`` one per block of frequencies); there the
receptances carry omega^2 and G_res is one more column of it, so that the product is -A_c and
omega^2 sum h Q as they are, and the elimination works in place on its rows.

The kernels take named bundles of arrays (:class:`CarrierArrays`, :class:`UnitArrays`,
:class:`Outputs`, :class:`PsdOutputs`), unpacked at the top into the short names of the formulas.
A leading axis of length S is the sample; length 1 means "the same for every sample". That holds
for the frequencies too: ``CarrierArrays.omega`` (S|1, F) is each sample's own F frequencies, in
any order (per-sample refinement, :mod:`~impmob_uq.physics.refine`), or one common grid (1, F),
and the input PSDs and mean-square weights follow it; a common grid gives the numbers of a
per-sample one whose rows are all that grid, bit for bit.

They give the same numbers as the numpy path (:func:`~impmob_uq.physics.coupling.transfer_functions`
and :func:`~impmob_uq.physics.response.response_psd`; the tests check 1e-12 agreement). Import
fails without numba; the solver then uses numpy.
"""

from functools import lru_cache
from typing import NamedTuple

import numba
import numpy as np

#: a symmetric-elimination pivot smaller than this times its row's largest entry is "weak": that
#: frequency is redone with the pivoted LU
WEAK_PIVOT_RATIO = 1e-6
#: ``stop_after`` value of the symmetric kernel that runs every stage
STAGE_ALL = 99
#: frequencies per block of the symmetric kernel (the innermost, vectorized loop length)
FREQ_BLOCK = 128


class CarrierArrays(NamedTuple):
    """Carrier side of the kernels (float64, C-contiguous)."""

    omega: np.ndarray  #: (S|1, F) [rad/s]: each sample's frequencies, or (1, F) one common grid
    wn2: np.ndarray  #: (S, n) omega_n^2 [rad^2/s^2]
    damp_per_omega: np.ndarray  #: (S, n) D_n = damp_per_omega * omega + damp_const (viscous: 2 xi omega_n)
    damp_const: np.ndarray  #: (S, n) (hysteretic: zeta omega_n^2)
    modal: np.ndarray  #: (S|1, n, K) _kernel, (S|1, K, n) _kernel_sym; K = upper triangle of phi phi^T, then Q
    g_res: np.ndarray  #: (S|1, p*p) residual compliance [m/N] (zeros when switched off)
    g_res_factor_re: np.ndarray  #: (S|1, F) real part of the damped residual's factor r; (1, 0): r = 1
    g_res_factor_im: np.ndarray  #: (S|1, F) imaginary part of r; (1, 0): r = 1
    rigid: np.ndarray  #: (p, n_src) frequency-independent part R of A0 (rigid-body shapes)


class UnitArrays(NamedTuple):
    """Equipment side: every unit's modes concatenated; block b owns DOFs and modes by pointers."""

    block_dofs: np.ndarray  #: (sum d_b,) int64 carrier DOF of each block row
    block_ptr: np.ndarray  #: (n_blocks + 1,) int64 start of each block in block_dofs
    mode_ptr: np.ndarray  #: (n_blocks + 1,) int64 start of each block's modes
    dof_block: np.ndarray  #: (p,) int64 block of each DOF (symmetric kernel only)
    wn2: np.ndarray  #: (S, m) unit omega_n^2
    damp_per_omega: np.ndarray  #: (S, m) 2 xi omega_n
    participation: np.ndarray  #: (S, m, dmax) L_n
    direction: np.ndarray  #: (S, m, dmax) L_n / |L_n|
    residual_mass: np.ndarray  #: (S, n_blocks, dmax, dmax) m_B


class Outputs(NamedTuple):
    """Transfer functions written by the kernels (complex128)."""

    h_force: np.ndarray  #: (S, F, p, n_src)
    h_accel: np.ndarray  #: (S, F, p, n_src)
    free_accel: np.ndarray  #: (S, F, p, n_src)
    h_modal: np.ndarray  #: (S, F, m, n_src)


class PsdOutputs(NamedTuple):
    """PSD mode of the symmetric kernel: auto-PSDs straight into the channel columns."""

    enabled: bool
    input_psd: np.ndarray  #: (S|1, F, n_src) [SI], at each sample's frequencies
    cols: np.ndarray  #: (3, p) int64 channel of each DOF's accel / force / free accel (-1 = none)
    cols_modal: np.ndarray  #: (m,) int64 channel of each unit mode (-1 = none)
    col_scale: np.ndarray  #: (n_channels,) SI -> output unit (1/g0^2 on translation accelerations)
    psd: np.ndarray  #: (S, F, n_channels) float64
    sample_scale: np.ndarray  #: (S,) factor on every PSD of sample s, after col_scale; (0,): none
    weights: np.ndarray  #: (S|1, F) weights of the mean squares; (1, 0): none
    mean_square: np.ndarray  #: (S, n_channels) sum_f psd[s, f, c] weights[f], in frequency order; (1, 1) unused


class PsdRequest(NamedTuple):
    """What :func:`fused_transfer_functions` needs to write PSDs instead of transfer functions.

    ``sample_scale`` (S,) multiplies every PSD of sample s (after ``col_scale``: the runner's
    excitation-level factor); ``weights`` (F,) asks for the mean squares
    ``sum_f psd[s, f, c] weights[f]``, added in frequency order (numpy's
    ``np.sum(psd * weights[:, None], axis=-2)``, bit for bit). With per-sample frequencies
    (omega (S, F)) ``input_psd`` is (S, F, n_src) and ``weights`` (S, F), each sample's at its own
    frequencies ((1, F, n_src) and (1, F): the same for every sample)."""

    input_psd: np.ndarray  #: (F, n_src) or (S|1, F, n_src) [SI]
    cols: np.ndarray  #: (3, p) int
    cols_modal: np.ndarray  #: (m,) int
    col_scale: np.ndarray  #: (n_channels,)
    sample_scale: np.ndarray | None = None  #: (S,) or None
    weights: np.ndarray | None = None  #: (F,), (S|1, F) or None


@numba.njit(cache=True, fastmath=False, boundscheck=False)
def _kernel(car, units, out, status):  # pragma: no cover - compiled
    """General case: block-diagonal M~, LU with partial pivoting per (sample, frequency).

    ``status`` (2,) int64 gets (sample, frequency index) of a singular matrix, else stays -1.
    """
    omega, wn2, dc1, dc0, pq, gres, grf_re, grf_im, rr = car
    bdof, bptr, mptr, _dof_block, uwn2, uc1, ul, ulhat, umb = units
    hf_out, hu_out, a0_out, hm_out = out
    damped = grf_re.shape[1] > 0
    n_s, n_m = wn2.shape
    n_f = omega.shape[1]
    p = rr.shape[0]
    n_src = rr.shape[1]
    n_blk = bptr.shape[0] - 1
    n_tri = p * (p + 1) // 2
    hh = np.empty((2 * n_f, n_m))
    ac = np.empty((p, p), dtype=np.complex128)
    mat = np.empty((p, p), dtype=np.complex128)
    rhs = np.empty((p, n_src), dtype=np.complex128)
    a0 = np.empty((p, n_src), dtype=np.complex128)
    x = np.empty((p, n_src), dtype=np.complex128)
    hu = np.empty((p, n_src), dtype=np.complex128)
    tm = np.empty(uwn2.shape[1], dtype=np.complex128)
    mt = np.empty((6, 6), dtype=np.complex128)
    for s in range(n_s):
        sp = s if pq.shape[0] > 1 else 0
        sg = s if gres.shape[0] > 1 else 0
        sr = s if grf_re.shape[0] > 1 else 0
        so = s if omega.shape[0] > 1 else 0
        for fi in range(n_f):  # Eq. (13): h_n = 1 / (omega_n^2 - omega^2 + j D_n), rows [Re; Im]
            w = omega[so, fi]
            for n in range(n_m):
                dr = wn2[s, n] - w * w
                di = dc1[s, n] * w + dc0[s, n]
                den = dr * dr + di * di
                hh[fi, n] = dr / den
                hh[n_f + fi, n] = -di / den
        # modal sums for all frequencies at once, one BLAS product (numba's np.dot):
        # columns = upper triangle of sum_n h_n phi_n phi_n^T, then sum_n h_n Q_n
        mod = np.dot(hh, pq[sp])
        for fi in range(n_f):
            w = omega[so, fi]
            w2 = w * w
            gfr = grf_re[sr, fi] if damped else 1.0
            gfi = grf_im[sr, fi] if damped else 0.0
            k = 0
            for i in range(p):
                for l in range(i, p):
                    g = gres[sg, i * p + l]
                    v = complex(-w2 * (mod[fi, k] + g * gfr), -w2 * (mod[n_f + fi, k] + g * gfi))
                    ac[i, l] = v
                    ac[l, i] = v
                    k += 1
            for i in range(p):
                for j in range(n_src):
                    a0[i, j] = complex(rr[i, j] + w2 * mod[fi, n_tri + i * n_src + j],
                                       w2 * mod[n_f + fi, n_tri + i * n_src + j])
                    rhs[i, j] = 0.0
                for l in range(p):
                    mat[i, l] = 1.0 if i == l else 0.0
            # unit apparent masses (Eq. 16) and the block rows of (I + M~ A_c), M~ A0 (Eq. 17)
            for b in range(n_blk):
                d = bptr[b + 1] - bptr[b]
                if d == 1:  # one interface DOF (the common case): scalar apparent mass
                    mr = umb[s, b, 0, 0]
                    mi = 0.0
                    for mm in range(mptr[b], mptr[b + 1]):
                        dr = uwn2[s, mm] - w2
                        di = uc1[s, mm] * w
                        den = dr * dr + di * di
                        # T = (wn^2 + j di) / (dr + j di)
                        tr = (uwn2[s, mm] * dr + di * di) / den
                        ti = (di * dr - uwn2[s, mm] * di) / den
                        tm[mm] = complex(tr, ti)
                        c = ul[s, mm, 0] * ul[s, mm, 0]
                        mr += c * tr
                        mi += c * ti
                    m = complex(mr, mi)
                    row = bdof[bptr[b]]
                    for j in range(p):
                        mat[row, j] += m * ac[row, j]
                    for j in range(n_src):
                        rhs[row, j] += m * a0[row, j]
                    continue
                for ii in range(d):
                    for kk in range(d):
                        mt[ii, kk] = umb[s, b, ii, kk]
                for mm in range(mptr[b], mptr[b + 1]):
                    num = complex(uwn2[s, mm], uc1[s, mm] * w)
                    t = num / complex(uwn2[s, mm] - w2, uc1[s, mm] * w)
                    tm[mm] = t
                    for ii in range(d):
                        for kk in range(d):
                            c = ul[s, mm, ii] * ul[s, mm, kk]
                            mt[ii, kk] += complex(c * t.real, c * t.imag)
                for ii in range(d):
                    row = bdof[bptr[b] + ii]
                    for kk in range(d):
                        m = mt[ii, kk]
                        col = bdof[bptr[b] + kk]
                        for j in range(p):
                            mat[row, j] += m * ac[col, j]
                        for j in range(n_src):
                            rhs[row, j] += m * a0[col, j]
            # LU with partial pivoting (Eqs. 25-26)
            for c in range(p):
                piv = c
                best = abs(mat[c, c].real) + abs(mat[c, c].imag)
                for i in range(c + 1, p):
                    v = abs(mat[i, c].real) + abs(mat[i, c].imag)
                    if v > best:
                        best = v
                        piv = i
                if best == 0.0:
                    status[0] = s
                    status[1] = fi
                    return
                if piv != c:
                    for j in range(p):
                        t2 = mat[c, j]
                        mat[c, j] = mat[piv, j]
                        mat[piv, j] = t2
                    for j in range(n_src):
                        t2 = rhs[c, j]
                        rhs[c, j] = rhs[piv, j]
                        rhs[piv, j] = t2
                inv = 1.0 / mat[c, c]
                for i in range(c + 1, p):
                    fct = mat[i, c] * inv
                    if fct != 0:
                        for j in range(c + 1, p):
                            mat[i, j] -= fct * mat[c, j]
                        for j in range(n_src):
                            rhs[i, j] -= fct * rhs[c, j]
            for j in range(n_src):
                for i in range(p - 1, -1, -1):
                    acc = rhs[i, j]
                    for l in range(i + 1, p):
                        acc -= mat[i, l] * x[l, j]
                    x[i, j] = acc / mat[i, i]
            # H_U = A0 - A_c H_F (Eqs. 27-28)
            for i in range(p):
                for j in range(n_src):
                    acc = a0[i, j]
                    for l in range(p):
                        acc -= ac[i, l] * x[l, j]
                    hu[i, j] = acc
                    hf_out[s, fi, i, j] = x[i, j]
                    hu_out[s, fi, i, j] = acc
                    a0_out[s, fi, i, j] = a0[i, j]
            # modal-mass absolute accelerations: T_n (Lhat_n . U1)
            for b in range(n_blk):
                d = bptr[b + 1] - bptr[b]
                for mm in range(mptr[b], mptr[b + 1]):
                    for j in range(n_src):
                        acc = 0.0j
                        for ii in range(d):
                            c = ulhat[s, mm, ii]
                            v = hu[bdof[bptr[b] + ii], j]
                            acc += complex(c * v.real, c * v.imag)
                        hm_out[s, fi, mm, j] = tm[mm] * acc


def _unit_arrays(units, block_dofs, S: int, p: int, directions: bool = True) -> UnitArrays:
    """Concatenate the units' modal data into the kernels' :class:`UnitArrays` (batched to S).

    ``directions=False`` leaves ``direction`` (L_n / |L_n|, read by ``_kernel`` only) a (1, 1, 1)
    placeholder; :func:`_with_directions` fills it in.
    """
    n_u = [int(u.n_modes) for u in units]
    d_u = [int(u.n_dof) for u in units]
    m_tot = sum(n_u)
    dmax = max(d_u + [1])
    mptr = np.zeros(len(units) + 1, np.int64)
    mptr[1:] = np.cumsum(n_u)
    fn = np.empty((S, m_tot))
    xi = np.empty((S, m_tot))
    ul = np.zeros((S, m_tot, dmax))
    umb = np.zeros((S, max(len(units), 1), dmax, dmax))
    for b, u in enumerate(units):  # numpy broadcasts an unbatched unit over the samples
        m0, m1, d = mptr[b], mptr[b + 1], d_u[b]
        fn[:, m0:m1] = u.natural_frequency_hz
        xi[:, m0:m1] = u.damping_ratio
        ul[:, m0:m1, :d] = u.participation
        umb[:, b, :d, :d] = u.residual_mass
    wn = 2 * np.pi * fn
    uc1 = 2 * xi * wn
    uwn2 = wn**2
    if block_dofs:
        bdof = np.concatenate([np.asarray(d, dtype=np.int64) for d in block_dofs])
        lens = [len(d) for d in block_dofs]
    else:
        bdof, lens = np.zeros(0, np.int64), []
    bptr = np.zeros(len(lens) + 1, np.int64)
    bptr[1:] = np.cumsum(lens)
    dof_block = np.zeros(p, np.int64)
    dof_block[bdof] = np.arange(len(lens)).repeat(lens) if lens else 0
    ua = UnitArrays(bdof, bptr, mptr, dof_block, uwn2, uc1, ul, np.zeros((1, 1, 1)), umb)
    return _with_directions(ua) if directions else ua


def _with_directions(ua: UnitArrays) -> UnitArrays:
    """``ua`` with ``direction`` = L_n / |L_n| (0 for a massless mode)."""
    ul = ua.participation
    nrm = np.sqrt(np.sum(ul**2, axis=-1, keepdims=True))
    return ua._replace(direction=ul / np.where(nrm > 0, nrm, 1.0))


def _sample(arr: np.ndarray, s: int) -> np.ndarray:
    """Sample ``s`` of an (S|1, ...) array, as a (1, ...) array."""
    return arr[s:s + 1] if arr.shape[0] > 1 else arr


def _sample_freqs(arr: np.ndarray, s: int, fi: np.ndarray) -> np.ndarray:
    """Frequencies ``fi`` of sample ``s`` of an (S|1, F) array (omega, or a factor: (1, 0) = none), as (1, k)."""
    return arr if arr.shape[1] == 0 else np.ascontiguousarray(_sample(arr, s)[:, fi])


@lru_cache(maxsize=16)
def _triu(p: int) -> tuple[np.ndarray, np.ndarray]:
    """``np.triu_indices(p)`` (the kernels' order of the upper triangle), made once per size."""
    return np.triu_indices(p)


def _modal_sym(pp_tri: np.ndarray, qq: np.ndarray, g_res: np.ndarray, p: int) -> np.ndarray:
    """The symmetric kernel's modal matrix (S|1, K, n or n + 1), K = n_tri + p n_src: the rows
    phi phi^T (upper triangle; ``pp_tri`` (S|1, n, n_tri)) and Q (``qq`` (S|1, n, p n_src)) over
    the modes, and, for a nonzero residual G_res (S|1, p*p), one more column with its upper
    triangle (0 on the Q rows)."""
    iu, ju = _triu(p)
    n_tri = iu.size
    g_tri = g_res[:, iu * p + ju]
    has_g = bool(np.any(g_tri))
    n = pp_tri.shape[1]
    sq = max(pp_tri.shape[0], qq.shape[0], g_tri.shape[0] if has_g else 1)
    out = np.empty((sq, n_tri + qq.shape[2], n + has_g))
    out[:, :n_tri, :n] = np.swapaxes(pp_tri, 1, 2)
    out[:, n_tri:, :n] = np.swapaxes(qq, 1, 2)
    if has_g:
        out[:, :n_tri, n] = g_tri
        out[:, n_tri:, n] = 0.0
    return out


def _modal_kernel(pp_tri: np.ndarray, qq: np.ndarray) -> np.ndarray:
    """``_kernel``'s modal matrix (S|1, n, K): the upper triangle of phi phi^T, then Q."""
    sq = max(pp_tri.shape[0], qq.shape[0])
    return np.concatenate([np.broadcast_to(pp_tri, (sq,) + pp_tri.shape[1:]),
                           np.broadcast_to(qq, (sq,) + qq.shape[1:])], axis=-1)


def fused_transfer_functions(omega, wn2, dc1, dc0, pp, gres, qq, rr, units, block_dofs, use_symmetric=True,
                             psd_request: PsdRequest | None = None, gres_factor=None, stop_after=STAGE_ALL):
    """Evaluate the coupled transfer functions for every sample and frequency in one compiled pass.

    Parameters
    ----------
    omega : (n_freq,) or (S or 1, n_freq) [rad/s]
        One common grid, or each sample's own frequencies (in any order; per-sample refinement);
        (1, n_freq) is the common grid (n_freq,), bit for bit.
    wn2 : (S, n_modes) carrier omega_n^2 [rad^2/s^2]
    dc1, dc0 : (S, n_modes) damping term D_n = dc1 * omega + dc0 (viscous: dc1 = 2 xi omega_n;
        hysteretic: dc0 = zeta omega_n^2)
    pp : (S or 1, n_modes, p, p) phi_n phi_n^T [1/kg]
    gres : (S or 1, p, p) real residual compliance [m/N] (zeros when switched off)
    qq : (S or 1, n_modes, p, n_src) so that A0 = rr + omega^2 sum_n h_n qq_n
    rr : (p, n_src) frequency-independent part of A0 (rigid-body shapes)
    units : list of EquipmentUnit (batched to S or unbatched)
    block_dofs : list of int sequences (carrier DOF of each unit's interface DOFs)
    psd_request : PsdRequest or None
        Write the auto-PSDs of uncorrelated sources (Eqs. 29-30) straight into the channel
        columns (-1 = not wanted) instead of the transfer functions, each column multiplied by
        its ``col_scale`` (and each sample by ``sample_scale``), and, with ``weights``, their
        weighted sums over frequency. Only in the symmetric case; else ignored. Its
        ``input_psd`` (n_freq, n_src) or (S or 1, n_freq, n_src) and ``weights`` (n_freq,) or
        (S or 1, n_freq) are at the frequencies of ``omega`` (per sample when it is).
    gres_factor : (S or 1, n_freq) complex or None
        Factor r of the damped residual, ``A_c = -omega^2 (... + r G_res)`` (None: r = 1).
    stop_after : int
        Benchmarks only: the symmetric kernel stops each sample after that stage (see
        ``_kernel_sym``); the outputs are then incomplete.

    Returns
    -------
    h_force, h_accel, a0 : (S, n_freq, p, n_src) complex (None in PSD mode)
    h_modal : (S, n_freq, n_unit_modes, n_src) complex (modal-mass absolute acceleration per source)
    psd : (S, n_freq, n_channels) or None (PSD mode only), times ``psd_request.sample_scale``
    mean_square : (S, n_channels) or None (PSD mode with ``psd_request.weights`` only)

    Raises
    ------
    SolverError
        If an interface matrix is singular (names the sample and frequency index).
    """
    from ..errors import ShapeError, SolverError

    S = wn2.shape[0]
    omega = np.asarray(omega, float)
    omega = omega[None] if omega.ndim == 1 else omega  # the kernels take (S|1, F)
    nf = omega.shape[1]
    if omega.ndim != 2 or omega.shape[0] not in (1, S):
        raise ShapeError(f"fused_transfer_functions: omega has shape {omega.shape}; expected ({nf},), (1, {nf}) "
                         f"or ({S}, {nf}) (one row per sample)")
    p, n_src = rr.shape
    symmetric = bool(use_symmetric and all(len(d) == 1 for d in block_dofs)
                     and sorted(int(d[0]) for d in block_dofs) == list(range(p)))
    ua = _unit_arrays(units, block_dofs, S, p, directions=not symmetric)
    m_tot = ua.wn2.shape[1]
    if symmetric:  # the symmetric form adds 1 / M~ (Eq. 16): a unit without any mass needs the other form
        mass = np.abs(ua.residual_mass[:, :, 0, 0])  # (S, n_blocks)
        lm = np.abs(ua.participation[:, :, 0])  # (S, m)
        if lm.shape[1] and np.all(np.diff(ua.mode_ptr) > 0):  # every block has modes: one reduceat
            mass += np.add.reduceat(lm, ua.mode_ptr[:-1], axis=1)
        else:
            for b in range(mass.shape[1]):
                mass[:, b] += lm[:, int(ua.mode_ptr[b]):int(ua.mode_ptr[b + 1])].sum(axis=1)
        symmetric = bool(np.all(mass > 0))
        if not symmetric:
            ua = _with_directions(ua)
    psd_mode = psd_request is not None and symmetric
    shape_h = (1, 1) if psd_mode else (S, nf)
    out = Outputs(*(np.empty(shape_h + (k, n_src), complex) for k in (p, p, p, m_tot)))
    if psd_mode:
        col_scale = np.ascontiguousarray(psd_request.col_scale, float)
        n_ch = col_scale.shape[0]
        s_scale, wts = psd_request.sample_scale, psd_request.weights
        s_in = np.asarray(psd_request.input_psd, float)
        s_in = s_in[None] if s_in.ndim == 2 else s_in
        wts = None if wts is None else np.asarray(wts, float)
        wts = None if wts is None else (wts[None] if wts.ndim == 1 else wts)
        for name, x, want in (("input_psd", s_in, (nf, n_src)), ("weights", wts, (nf,))):
            if x is not None and (x.ndim != len(want) + 1 or x.shape[1:] != want or x.shape[0] not in {1, S}):
                raise ShapeError(f"PsdRequest.{name}: shape {x.shape}; expected {want} or (1 or {S}, "
                                 f"{', '.join(map(str, want))}) at the frequencies of omega {omega.shape}")
        pso = PsdOutputs(True, np.ascontiguousarray(s_in),
                         np.ascontiguousarray(psd_request.cols, np.int64),
                         np.ascontiguousarray(psd_request.cols_modal, np.int64), col_scale,
                         np.empty((S, nf, n_ch)),  # every column written (0 if not requested)
                         np.zeros(0) if s_scale is None else np.ascontiguousarray(np.asarray(s_scale, float).reshape(S)),
                         np.zeros((1, 0)) if wts is None else np.ascontiguousarray(wts),
                         np.zeros((1, 1)) if wts is None else np.empty((S, n_ch)))
    else:
        pso = PsdOutputs(False, np.zeros((1, 1, 1)), np.zeros((3, 1), np.int64), np.zeros(1, np.int64), np.ones(1),
                         np.zeros((1, 1, 1)), np.zeros(0), np.zeros((1, 0)), np.zeros((1, 1)))
    status = np.array([-1, -1], dtype=np.int64)
    iu, ju = _triu(p)
    pp_tri = pp[..., iu, ju]  # (S|1, n, n_tri)
    qq = qq.reshape(qq.shape[0], qq.shape[1], p * n_src)
    if gres_factor is None:  # r = 1 (Eq. 20): an empty factor, the kernels skip the product
        grf = np.ones((1, 0), complex)
    else:
        grf = np.asarray(gres_factor, complex)
    car = CarrierArrays(np.ascontiguousarray(omega), np.ascontiguousarray(wn2, float),
                        np.ascontiguousarray(dc1, float), np.ascontiguousarray(dc0, float),
                        np.zeros((1, 1, 1)),  # the modal matrix: each kernel's own layout below
                        np.ascontiguousarray(np.real(gres).reshape(gres.shape[0], p * p), float),
                        np.ascontiguousarray(grf.real, float), np.ascontiguousarray(grf.imag, float),
                        np.ascontiguousarray(np.real(rr), float))
    if symmetric:
        weak = np.zeros((S, nf), np.int8)
        _kernel_sym(car._replace(modal=_modal_sym(pp_tri, qq, car.g_res, p)), ua, out, weak, pso,
                    float(WEAK_PIVOT_RATIO), int(stop_after))
        redo = np.flatnonzero(weak.any(axis=1))
        if redo.size:
            car = car._replace(modal=np.ascontiguousarray(_modal_kernel(pp_tri, qq), float))
        for s in redo:  # weak pivots: the pivoted kernel on those frequencies
            fi = np.flatnonzero(weak[s])
            sub_out = Outputs(*(np.empty((1, fi.size) + x.shape[2:], complex) for x in out))
            sub_car = car._replace(omega=_sample_freqs(car.omega, s, fi), wn2=car.wn2[s:s + 1],
                                   damp_per_omega=car.damp_per_omega[s:s + 1],
                                   damp_const=car.damp_const[s:s + 1], modal=_sample(car.modal, s),
                                   g_res=_sample(car.g_res, s),
                                   g_res_factor_re=_sample_freqs(car.g_res_factor_re, s, fi),
                                   g_res_factor_im=_sample_freqs(car.g_res_factor_im, s, fi))
            sub_units = _with_directions(ua._replace(**{k: getattr(ua, k)[s:s + 1] for k in
                                                        ("wn2", "damp_per_omega", "participation", "residual_mass")}))
            _kernel(sub_car, sub_units, sub_out, status)
            if status[0] >= 0:
                status[0] = s
                status[1] = fi[status[1]]
                break
            if psd_mode:  # the PSDs of the redone frequencies (Eqs. 29-30, uncorrelated sources)
                w = _sample(pso.input_psd, s)[0, fi]  # (k, n_src)
                cols, cols_modal, psd = pso.cols, pso.cols_modal, pso.psd
                o_hf, o_hu, o_a0, o_hm = (np.abs(o[0]) ** 2 for o in sub_out)
                for i in range(p):
                    for c, val in ((cols[0, i], o_hu[:, i]), (cols[1, i], o_hf[:, i]), (cols[2, i], o_a0[:, i])):
                        if c >= 0:
                            psd[s, fi, c] = np.sum(val * w, axis=-1) * col_scale[c]
                for mm in range(m_tot):
                    if cols_modal[mm] >= 0:
                        psd[s, fi, cols_modal[mm]] = np.sum(o_hm[:, mm] * w, axis=-1) * col_scale[cols_modal[mm]]
                if pso.sample_scale.shape[0]:
                    psd[s, fi] *= pso.sample_scale[s]
                if pso.weights.shape[1]:  # the sample's mean squares again, as the kernel adds them
                    pso.mean_square[s] = np.sum(psd[s] * _sample(pso.weights, s)[0][:, None], axis=0)
            else:
                for x, o in zip(out, sub_out):
                    x[s, fi] = o[0]
    else:
        _kernel(car._replace(modal=np.ascontiguousarray(_modal_kernel(pp_tri, qq), float)), ua, out, status)
    if status[0] >= 0:
        raise SolverError(
            f"singular interface matrix (I + M~ A_c) at sample {int(status[0])}, frequency index {int(status[1])}"
        )
    if psd_mode:
        return None, None, None, None, pso.psd, (pso.mean_square if pso.weights.shape[1] else None)
    return (*out, None, None)


@numba.njit(cache=True, fastmath=False, boundscheck=False, error_model="numpy")
def _pivot(src, tri, c, p, c0, rowmax, pv, wk, weak_ratio):  # pragma: no cover - compiled
    """1 / B[c, c] of a block into ``pv`` ([Re | Im]); a weak pivot (see ``_kernel_sym``) counts
    in ``wk`` and is replaced by 1 (its frequency is redone)."""
    nb = FREQ_BLOCK
    for q in range(nb):
        rowmax[q] = 0.0
    for l in range(c + 1, p):
        a_ = src[tri[c, l], c0:c0 + 2 * nb]
        for q in range(nb):
            v = abs(a_[q]) + abs(a_[nb + q])
            rowmax[q] = max(rowmax[q], v)
    a_ = src[tri[c, c], c0:c0 + 2 * nb]
    for q in range(nb):
        a = a_[q]
        bb = a_[nb + q]
        v = abs(a) + abs(bb)
        ok = (v > weak_ratio * rowmax[q]) & (v != 0.0)
        wk[q] += 0.0 if ok else 1.0
        a = a if ok else 1.0
        bb = bb if ok else 0.0
        inv = 1.0 / (a * a + bb * bb)
        pv[q] = a * inv
        pv[nb + q] = -bb * inv


@numba.njit(cache=True, fastmath=False, boundscheck=False, error_model="numpy")
def _factor(a_, pv, fc, off):  # pragma: no cover - compiled
    """fc[off:off + 2 NB] = a_ * pv (complex, [Re | Im])."""
    nb = FREQ_BLOCK
    for q in range(nb):
        fc[off + q] = a_[q] * pv[q] - a_[nb + q] * pv[nb + q]
        fc[off + nb + q] = a_[q] * pv[nb + q] + a_[nb + q] * pv[q]


@numba.njit(cache=True, fastmath=False, boundscheck=False, error_model="numpy")
def _update1(d, u, fc):  # pragma: no cover - compiled
    """d -= fc[:2 NB] * u (complex, [Re | Im])."""
    nb = FREQ_BLOCK
    for q in range(nb):
        d[q] -= fc[q] * u[q] - fc[nb + q] * u[nb + q]
        d[nb + q] -= fc[q] * u[nb + q] + fc[nb + q] * u[q]


@numba.njit(cache=True, fastmath=False, boundscheck=False, error_model="numpy")
def _sub2(d, a1, u1, a2, u2):  # pragma: no cover - compiled
    """d = (d - a1 * u1) - a2 * u2 (complex, [Re | Im])."""
    nb = FREQ_BLOCK
    for q in range(nb):
        dr = d[q] - (a1[q] * u1[q] - a1[nb + q] * u1[nb + q])
        di = d[nb + q] - (a1[q] * u1[nb + q] + a1[nb + q] * u1[q])
        d[q] = dr - (a2[q] * u2[q] - a2[nb + q] * u2[nb + q])
        d[nb + q] = di - (a2[q] * u2[nb + q] + a2[nb + q] * u2[q])


@numba.njit(cache=True, fastmath=False, boundscheck=False, error_model="numpy")
def _update2(d, u, u2, fc):  # pragma: no cover - compiled
    """d = (d - fc[:2 NB] * u) - fc[2 NB:] * u2 (complex, [Re | Im]), rounded as two updates."""
    nb = FREQ_BLOCK
    for q in range(nb):
        dr = d[q] - (fc[q] * u[q] - fc[nb + q] * u[nb + q])
        di = d[nb + q] - (fc[q] * u[nb + q] + fc[nb + q] * u[q])
        d[q] = dr - (fc[2 * nb + q] * u2[q] - fc[3 * nb + q] * u2[nb + q])
        d[nb + q] = di - (fc[2 * nb + q] * u2[nb + q] + fc[3 * nb + q] * u2[q])


@numba.njit(cache=True, fastmath=False, boundscheck=False, error_model="numpy")
def _kernel_sym(car, units, out, weak, psd_req, weak_ratio, stop_after):  # pragma: no cover - compiled
    """Frequency-vectorized variant for the symmetric case (every DOF carries one 1-DOF unit).

    Solves (M~^-1 + A_c) H_F = A0 by unpivoted symmetric elimination with the frequency as the
    innermost (SIMD) loop, in blocks of ``NB = FREQ_BLOCK`` frequencies. Every per-frequency
    quantity of a block is one float64 row of 2 NB: the real parts at [0, m), the imaginary parts
    at [NB, NB + m) (m <= NB frequencies in the block). The real and imaginary updates share one
    innermost loop; as the two halves of a row are a compile-time distance apart, LLVM needs no
    run-time alias check between them and vectorizes every loop within its limit of such checks
    (``error_model="numpy"``: no Python zero-division branch in the divisions).

    The receptances (Eq. 13) carry the factor omega^2 (``w^2 h_n``), laid out per frequency
    block like the rows above, each block's (n_h, 2 NB) contiguous (the last block padded with
    zeros past its m frequencies, so that every block loop has the constant length NB, which LLVM
    vectorizes best), and ``car.modal`` (S|1, K, n or n + 1) may
    end with the column of the residual G_res (upper triangle; zeros on the Q rows), whose
    receptance row is ``w^2 r``. One BLAS product per block (K x 2 NB, 90 kB for the MetOp
    case: it stays in cache for the stages that follow; one product over all frequencies of a
    sample, 0.85 MB, was 0.01-0.03 ms per sample slower) then gives, per frequency,
    ``B = -A_c = w^2 (sum_n h_n phi_n phi_n^T + r G_res)`` (upper triangle) and
    ``w^2 sum_n h_n Q_n``, and everything else is done in place on its rows, with no copy: the
    right-hand side ``A0 = R + w^2 sum h Q`` (Eqs. 21-22), then ``(B - M~^-1) y = A0``, so
    ``y = -H_F`` (the sign is restored on the transfer-function outputs; the PSDs take |y|^2).
    A frequency whose pivots are weak (|pivot| <= ``weak_ratio`` x largest |entry| of its row,
    or zero; |z| = |Re| + |Im|) is flagged in ``weak[s, f]``; the caller redoes it with the
    pivoted kernel. With ``psd_req.enabled`` the auto-PSDs of uncorrelated sources are written
    into ``psd_req.psd`` (every column: the requested ones computed, the others 0, through a
    channel-by-frequency block buffer so that the stores are contiguous) instead of the
    transfer functions into ``out``: |H_U|^2 = |H_F|^2 / |M~|^2 and the unit modes'
    |T_n H_U|^2 = |T_n|^2 |H_U|^2; the free accelerations' are taken before the elimination
    overwrites A0. ``psd_req.sample_scale`` (S,) multiplies each sample's PSDs after the column
    scale; with ``psd_req.weights`` (S|1, F) the mean squares ``sum_f psd[s, f, c] w[s, f]`` are
    added while the PSDs are stored, in frequency order, one product and one sum per term (no FMA:
    fastmath is off), which is numpy's ``np.sum(psd * w[..., :, None], axis=-2)`` bit for bit.

    Per-sample frequencies: with ``car.omega`` (S, F) the block rows of w^2 and w are laid out
    before the sample loop for every sample (one row for a common grid (1, F)), and with
    ``psd_req.input_psd`` (S, F, n_src) the source PSDs too; the loop reads sample s's rows.
    They take 16 bytes per sample and frequency (8 more per source for the PSDs). Filling
    them inside the loop instead made LLVM compile the unchanged back substitution worse
    (0.028-0.033 against 0.019 ms per MetOp sample on the common grid).

    ``stop_after`` (0-6) ends each sample's work after that stage (0 nothing, 1 receptances,
    2 modal sums, 3 free acceleration (the right-hand side, and its outputs), 4 unit apparent
    masses, 5 elimination, 6 back substitution; 7 = the outputs), for the benchmark's stage
    split; ``STAGE_ALL`` runs everything.
    """
    omega, wn2, dc1, dc0, pq, _gres, grf_re, grf_im, rr = car
    _bdof, _bptr, mptr, dof_block, uwn2, uc1, ul, _ulhat, umb = units
    hf_out, hu_out, a0_out, hm_out = out
    psd_mode, s_in, cols, cols_modal, col_scale, psd_out, s_scale, wts, ms_out = psd_req
    scaled = s_scale.shape[0] > 0
    want_ms = wts.shape[1] > 0
    damped = grf_re.shape[1] > 0
    per_f = omega.shape[0] > 1  # each sample's own frequencies (else one common grid)
    per_in = psd_mode and s_in.shape[0] > 1  # each sample's own input PSDs (else the same for all)
    n_s, n_m = wn2.shape
    n_h = pq.shape[2]  # n_m, or n_m + 1 with the residual's column
    n_f = omega.shape[1]
    p = rr.shape[0]
    n_src = rr.shape[1]
    n_tri = p * (p + 1) // 2
    m_u = uwn2.shape[1]
    tri = np.empty((p, p), dtype=np.int64)
    k = 0
    for i in range(p):
        for l in range(i, p):
            tri[i, l] = k
            tri[l, i] = k
            k += 1
    want_modal = True  # keep T_n of every unit mode (modal outputs)
    if psd_mode:
        want_modal = False
        for mm in range(cols_modal.shape[0]):
            if cols_modal[mm] >= 0:
                want_modal = True
    nb = FREQ_BLOCK
    n_blk = (n_f + nb - 1) // nb
    # per sample (one row for a common grid) and block: w^2 at [0, m), w at [nb, nb + m); 0 past m
    wo = np.zeros((omega.shape[0], n_blk, 2 * nb))
    for so in range(omega.shape[0]):
        for fb in range(n_blk):
            f0 = fb * nb
            for q in range(min(nb, n_f - f0)):
                wo[so, fb, q] = omega[so, f0 + q] * omega[so, f0 + q]
                wo[so, fb, nb + q] = omega[so, f0 + q]
    # one block's receptances (n_h, 2 NB) [Re | Im]; the last block padded with zeros past its m
    # frequencies (w = 0 there), so that every block loop runs over NB
    hh = np.zeros((n_h, 2 * nb))
    mod = np.empty((pq.shape[1], 2 * nb))  # one block's BLAS product, written in place block by block
    mc = np.empty((p, 2 * nb))  # unit apparent masses M~_i
    minv = np.empty((p, nb))  # 1 / |M~_i|^2
    pc = np.empty((p, 2 * nb))  # 1 / pivot
    tt = np.empty((m_u if want_modal else 1, 2 * nb))  # unit modal transmissibilities T_n
    rowmax = np.empty(nb)
    wk = np.empty(nb)
    fc = np.empty(4 * nb)  # elimination factors of two pivots, [Re | Im] each
    acc = np.empty(nb)
    n_ch = psd_out.shape[2]
    ob = np.zeros((n_ch if psd_mode else 1, nb))  # a block of PSD columns; unrequested ones stay 0
    msb = np.zeros(n_ch if psd_mode else 1)  # the mean squares of one sample, added in frequency order
    # source PSDs per sample (one row when the same for all), frequency contiguous, 0 past n_f
    sin_t = np.zeros((s_in.shape[0] if psd_mode else 1, n_src, nb * n_blk))
    for si in range(sin_t.shape[0]):
        for j in range(n_src):
            for fi in range(n_f):
                sin_t[si, j, fi] = s_in[si, fi, j] if psd_mode else 0.0
    for s in range(n_s):
        if stop_after == 0:
            continue
        so = s if per_f else 0
        si = s if per_in else 0
        sp = s if pq.shape[0] > 1 else 0
        sr = s if grf_re.shape[0] > 1 else 0
        sw = s if wts.shape[0] > 1 else 0
        for c in range(msb.shape[0]):
            msb[c] = 0.0
        for fb in range(n_blk):
            f0 = fb * nb
            m = min(nb, n_f - f0)
            w = wo[so, fb]
            for n in range(n_m):  # Eq. (13) receptances times w^2, [Re | Im] (0 past n_f: w = 0)
                a = wn2[s, n]
                b1 = dc1[s, n]
                b0 = dc0[s, n]
                h = hh[n]
                for q in range(nb):
                    w2 = w[q]
                    dr = a - w2
                    di = b1 * w[nb + q] + b0
                    inv = w2 / (dr * dr + di * di)
                    h[q] = dr * inv
                    h[nb + q] = -di * inv
            if n_h > n_m:  # the residual's row w^2 r (r = 1 undamped; 0 past n_f)
                h = hh[n_m]
                if damped:
                    g_r = grf_re[sr, f0:f0 + m]
                    g_i = grf_im[sr, f0:f0 + m]
                    for q in range(m):
                        h[q] = w[q] * g_r[q]
                        h[nb + q] = w[q] * g_i[q]
                    for q in range(m, nb):
                        h[q] = 0.0
                        h[nb + q] = 0.0
                else:
                    for q in range(nb):
                        h[q] = w[q]
                        h[nb + q] = 0.0
            if stop_after == 1:
                continue
            # the block's (n_tri + p n_src, 2 NB) BLAS product: rows B = -A_c (upper triangle), then
            # w^2 sum_n h_n Q_n; it stays in cache for the stages below, which work on it in place
            np.dot(pq[sp], hh, mod)
            if stop_after == 2:
                continue
            src = mod
            c0 = 0
            c1 = 2 * nb
            # free acceleration A0 = R + w^2 sum_n h_n Q_n (Eqs. 21-22), in place: the right-hand side
            for r in range(p * n_src):
                r0 = rr[r // n_src, r % n_src]
                if r0 != 0.0:
                    x = src[n_tri + r, c0:c1]
                    for q in range(nb):
                        x[q] += r0
            if psd_mode:  # the free accelerations' PSDs now: the elimination overwrites A0
                for i in range(p):
                    cz = cols[2, i]
                    if cz >= 0:
                        o = ob[cz]
                        for q in range(nb):
                            o[q] = 0.0
                        for j in range(n_src):
                            x = src[n_tri + i * n_src + j, c0:c1]
                            sj = sin_t[si, j, f0:f0 + nb]
                            for q in range(nb):
                                o[q] += (x[q] * x[q] + x[nb + q] * x[nb + q]) * sj[q]
                        sc = col_scale[cz]
                        for q in range(nb):
                            o[q] *= sc
            else:
                for i in range(p):
                    for j in range(n_src):
                        x = src[n_tri + i * n_src + j, c0:c1]
                        for q in range(m):
                            a0_out[s, f0 + q, i, j] = complex(x[q], x[nb + q])
            if stop_after == 3:
                continue
            # unit apparent masses M~_i (Eq. 16) and B_ii -= 1 / M~_i
            for i in range(p):
                b = dof_block[i]
                mt = mc[i]
                mb = umb[s, b, 0, 0]
                for q in range(nb):
                    mt[q] = mb
                    mt[nb + q] = 0.0
                for mm in range(mptr[b], mptr[b + 1]):
                    a = uwn2[s, mm]
                    c1m = uc1[s, mm]
                    l2 = ul[s, mm, 0] * ul[s, mm, 0]
                    if want_modal:
                        tn = tt[mm]
                        for q in range(nb):
                            dr = a - w[q]
                            di = c1m * w[nb + q]
                            inv = 1.0 / (dr * dr + di * di)
                            ta = (a * dr + di * di) * inv
                            tb = (di * dr - a * di) * inv
                            tn[q] = ta
                            tn[nb + q] = tb
                            mt[q] += l2 * ta
                            mt[nb + q] += l2 * tb
                    else:
                        for q in range(nb):
                            dr = a - w[q]
                            di = c1m * w[nb + q]
                            inv = 1.0 / (dr * dr + di * di)
                            mt[q] += l2 * ((a * dr + di * di) * inv)
                            mt[nb + q] += l2 * ((di * dr - a * di) * inv)
                mv = minv[i]
                d = src[tri[i, i], c0:c1]
                for q in range(nb):
                    inv = 1.0 / (mt[q] * mt[q] + mt[nb + q] * mt[nb + q])
                    mv[q] = inv
                    d[q] -= mt[q] * inv
                    d[nb + q] += mt[nb + q] * inv
            if stop_after == 4:
                continue
            # unpivoted symmetric elimination, frequency innermost, two pivots per pass over the
            # rows below them: B[i, l] = (B[i, l] - f_c B[c, l]) - f_c2 B[c2, l] in one loop (the
            # operations, and so the rounding, of two passes, with half the loads and stores of B[i, l])
            for q in range(nb):
                wk[q] = 0.0
            for c in range(0, p, 2):
                _pivot(src, tri, c, p, c0, rowmax, pc[c], wk, weak_ratio)
                if c + 1 == p:
                    break
                c2 = c + 1
                pv = pc[c]
                _factor(src[tri[c, c2], c0:c1], pv, fc, 0)  # row c2 by pivot c first
                for l in range(c2, p):
                    _update1(src[tri[c2, l], c0:c1], src[tri[c, l], c0:c1], fc)
                for j in range(n_src):
                    _update1(src[n_tri + c2 * n_src + j, c0:c1], src[n_tri + c * n_src + j, c0:c1], fc)
                _pivot(src, tri, c2, p, c0, rowmax, pc[c2], wk, weak_ratio)
                pv2 = pc[c2]
                for i in range(c + 2, p):
                    # fct = B[c, i] / B[c, c] (= B[i, c] / B[c, c] by symmetry), and of pivot c2
                    _factor(src[tri[c, i], c0:c1], pv, fc, 0)
                    _factor(src[tri[c2, i], c0:c1], pv2, fc, 2 * nb)
                    for l in range(i, p):
                        _update2(src[tri[i, l], c0:c1], src[tri[c, l], c0:c1], src[tri[c2, l], c0:c1], fc)
                    for j in range(n_src):
                        _update2(src[n_tri + i * n_src + j, c0:c1], src[n_tri + c * n_src + j, c0:c1],
                                 src[n_tri + c2 * n_src + j, c0:c1], fc)
            for q in range(m):
                weak[s, f0 + q] = 1 if wk[q] > 0.0 else 0
            if stop_after == 5:
                continue
            # back substitution
            for j in range(n_src):
                for i in range(p - 1, -1, -1):
                    d = src[n_tri + i * n_src + j, c0:c1]
                    for l in range(i + 1, p, 2):  # d -= B[i, l] y_l, two l per pass (rounded as one by one)
                        if l + 1 < p:
                            _sub2(d, src[tri[i, l], c0:c1], src[n_tri + l * n_src + j, c0:c1],
                                  src[tri[i, l + 1], c0:c1], src[n_tri + (l + 1) * n_src + j, c0:c1])
                        else:
                            _update1(d, src[n_tri + l * n_src + j, c0:c1], src[tri[i, l], c0:c1])
                    pv = pc[i]
                    for q in range(nb):
                        a = d[q]
                        bb = d[nb + q]
                        d[q] = a * pv[q] - bb * pv[nb + q]
                        d[nb + q] = a * pv[nb + q] + bb * pv[q]
            if stop_after == 6:
                continue
            # outputs: H_F = -y, H_U = H_F / M~, modal T_n H_U
            if psd_mode:  # auto-PSDs of uncorrelated sources (Eqs. 29-30) straight into channel columns
                for i in range(p):
                    b = dof_block[i]
                    for q in range(nb):
                        acc[q] = 0.0
                    for j in range(n_src):
                        d = src[n_tri + i * n_src + j, c0:c1]
                        sj = sin_t[si, j, f0:f0 + nb]
                        for q in range(nb):
                            acc[q] += (d[q] * d[q] + d[nb + q] * d[nb + q]) * sj[q]
                    ca = cols[0, i]
                    cf = cols[1, i]
                    mv = minv[i]
                    if cf >= 0:
                        sc = col_scale[cf]
                        o = ob[cf]
                        for q in range(nb):
                            o[q] = acc[q] * sc
                    if ca >= 0:
                        sc = col_scale[ca]
                        o = ob[ca]
                        for q in range(nb):
                            o[q] = acc[q] * mv[q] * sc
                    if want_modal:
                        for mm in range(mptr[b], mptr[b + 1]):
                            cm = cols_modal[mm]
                            if cm >= 0:
                                sc = col_scale[cm]
                                tn = tt[mm]
                                o = ob[cm]
                                for q in range(nb):
                                    o[q] = ((tn[q] * tn[q] + tn[nb + q] * tn[nb + q]) * (acc[q] * mv[q])) * sc
                if scaled:  # the sample's factor, after the column's (as psd * scale after the solve)
                    sc = s_scale[s]
                    for c in range(n_ch):
                        o = ob[c]
                        for q in range(nb):
                            o[q] *= sc
                for q in range(m):  # the block's rows of the (frequency, channel) output
                    for c in range(n_ch):
                        psd_out[s, f0 + q, c] = ob[c, q]
                if want_ms:  # the weighted sums in frequency order, from the rows just stored (in L1)
                    for q in range(m):
                        wq = wts[sw, f0 + q]
                        row = psd_out[s, f0 + q]
                        for c in range(n_ch):  # contiguous: vectorized over the channels
                            msb[c] += row[c] * wq
                    if fb == n_blk - 1:
                        for c in range(n_ch):
                            ms_out[s, c] = msb[c]
                continue
            # complex transfer functions
            for i in range(p):
                b = dof_block[i]
                mt = mc[i]
                mv = minv[i]
                for j in range(n_src):
                    d = src[n_tri + i * n_src + j, c0:c1]
                    for q in range(m):
                        fr = -d[q]
                        fim = -d[nb + q]
                        ur = (fr * mt[q] + fim * mt[nb + q]) * mv[q]
                        ui = (fim * mt[q] - fr * mt[nb + q]) * mv[q]
                        hf_out[s, f0 + q, i, j] = complex(fr, fim)
                        hu_out[s, f0 + q, i, j] = complex(ur, ui)
                        for mm in range(mptr[b], mptr[b + 1]):
                            hm_out[s, f0 + q, mm, j] = complex(tt[mm, q] * ur - tt[mm, nb + q] * ui,
                                                               tt[mm, q] * ui + tt[mm, nb + q] * ur)
