"""Carrier modal data from a Nastran SOL 103 result file (OP2), through pyNastran.

:func:`read_op2_modes` reads the eigenvalues and eigenvectors (every GRID the OP2 holds, or the
ones asked), turns the eigenvectors from each GRID's displacement frame (CD) to the basic frame
and converts them to SI. :func:`carrier_from_op2` builds a :class:`~impmob_uq.model.Carrier` at
the interface GRIDs from them.

Units: the run's consistent unit system is stated by the user (``"in-lbf-s"``, ``"mm-N-t"``, ...,
:data:`impmob_uq.fe.nastran_bdf.UNIT_SYSTEMS`). Nastran's mass matrix already holds
PARAM,WTMASS, so the mass unit M is the consistent one (force time^2 / length). Mass-normalized
shapes (``phi^T M phi = 1``) scale by ``1 / sqrt(M)`` (translations, kg^-1/2) and
``1 / (sqrt(M) L)`` (rotations, kg^-1/2 m^-1); participation factors by ``sqrt(M)`` (translation
directions) and ``sqrt(M) L`` (rotations).

Frames: OUGV1 eigenvectors and OQG1 constraint forces are in each GRID's CD frame. The frames
come from the OP2's geometry tables (``PARAM,OGEOM,YES``, the default) or from the deck
(``bdf_path``); without either, every GRID is taken in the basic frame (a note says so) and
rotational base directions, which need the GRID positions, are refused.

Participation factors ``L_nr = phi_n^T M D_r`` (``D_r`` the rigid-body motion of every DOF for a
unit base motion r), from, in order:

1. ``MEFFMASS`` output (matrix ``MPFACS``, 6 x n_modes): Nastran's own participation factors;
2. the modes' constraint forces (``SPCFORCES``): for a structure held at its base, the
   eigenproblem ``(K - lambda_n M) phi_n = q_n`` gives, with ``K D_r = 0`` (a rigid motion
   strains nothing), ``L_nr = phi_n^T M D_r = -q_n . D_r / lambda_n``: the base reaction of the
   mode, projected on the rigid motion, over its eigenvalue. Exact for any mass matrix (the
   constraint forces include the mass coupling to the held DOFs).

Where something is missing the error names the case-control request that writes it
(``DISP(PLOT) = ALL``, ``MEFFMASS(PLOT,PARTFAC) = YES``, ``SPCFORCES(PLOT) = ALL``).
The carrier mass comes from ``mass_kg``, else ``MEFFMASS``'s rigid-body mass (``RBMASS``),
else the grid point weight generator (``PARAM,GRDPNT``; ``wtmass`` converts its weight units).
The static compliance G of Eq. 20 (the residual of the truncated modes) is not in an OP2 of modes;
:func:`read_op2_static_compliance` reads it from a second OP2, of a SOL 101 run of the same model
held the same way, with one subcase per interface DOF loaded by a force or moment there
(``DISP(PLOT) = ALL`` and ``OLOAD(PLOT) = ALL`` in its case control): with the applied loads F
and the displacements U at the interface DOFs of every subcase (basic frame, SI), U = G F gives
G = U F^+ (any load sizes and directions, F of full rank).
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.nastran import pynastran, quiet
from ..model import DAMPING_MODELS, Carrier
from .nastran_bdf import UnitSystem, _local_axes, unit_system

__all__ = ["DOF_NAMES", "Op2CarrierReport", "Op2Modes", "carrier_from_op2", "read_op2_modes",
           "read_op2_static_compliance"]

DOF_NAMES = ("x", "y", "z", "rx", "ry", "rz")
#: a mode whose frequency is below this fraction of the highest one in the file is a rigid-body mode
RIGID_FRACTION = 1e-4


@dataclass(frozen=True)
class Op2Modes:
    """Eigenpairs of one SOL 103 subcase in SI and the basic frame.

    Attributes
    ----------
    frequency_hz : (n_modes,) [Hz]
        ``sqrt(|lambda|) / (2 pi)``, negative eigenvalues (rigid-body noise) included.
    eigenvalue : (n_modes,) [rad^2/s^2]
    mode_ids : (n_modes,) int
    grids : tuple of int
    shapes : (n_modes, n_grids, 6)
        Eigenvectors at ``grids`` in the basic frame: translations [m kg^-1/2], rotations
        [rad kg^-1/2] (mass-normalized when the run used NORM=MASS, the EIGRL default).
    positions_m : (n_grids, 3) [m] or None
        GRID positions in the basic frame (from the OP2's geometry or the deck).
    generalized_mass : (n_modes,) or None
        From the eigenvalue table (LAMA) in the consistent mass unit, when the OP2 holds it.
    units : str
    frames : str
        Where the CD frames came from (``"op2 geometry"``, ``"bdf"``, ``"assumed basic"``).
    """

    frequency_hz: np.ndarray
    eigenvalue: np.ndarray
    mode_ids: np.ndarray
    grids: tuple
    shapes: np.ndarray
    positions_m: np.ndarray | None
    generalized_mass: np.ndarray | None
    units: str
    frames: str


@dataclass
class Op2CarrierReport:
    """What :func:`carrier_from_op2` read and checked.

    Attributes
    ----------
    op2 : str
    units : str
    grids : dict {point: GRID id}
    n_modes : int
        Modes kept (at or below ``max_frequency_hz``).
    n_modes_file : int
    top_mode_file_hz : float [Hz]
        Highest mode in the file.
    max_frequency_hz : float or None
    participation_source : str
        ``"MEFFMASS (MPFACS)"`` or ``"SPC forces"``.
    mass_kg : float
    mass_source : str
    kept_fraction : dict {direction: sum of the kept modes' effective masses / rigid mass}
    frames : str
    notes : list of str
    """

    op2: str
    units: str
    grids: dict
    n_modes: int
    n_modes_file: int
    top_mode_file_hz: float
    max_frequency_hz: float | None
    participation_source: str
    mass_kg: float
    mass_source: str
    kept_fraction: dict
    frames: str
    notes: list = field(default_factory=list)

    def lines(self) -> list[str]:
        out = [f"OP2 {self.op2} (units {self.units}; frames: {self.frames})",
               f"modes: {self.n_modes} kept of {self.n_modes_file} (highest in file {self.top_mode_file_hz:.6g} Hz"
               + (f", kept to {self.max_frequency_hz:g} Hz)" if self.max_frequency_hz is not None else ")"),
               f"participation factors from {self.participation_source}",
               f"mass {self.mass_kg:.6g} kg ({self.mass_source})"]
        for d, fr in self.kept_fraction.items():
            out.append(f"direction {d}: effective mass of the kept modes {100 * fr:.2f} % of the rigid-body value")
        out += [f"note: {n}" for n in self.notes]
        return out


# --------------------------------------------------------------------------- reading
def _read(op2_path):
    path = Path(op2_path)
    if not path.is_file():
        raise InputError(f"op2_path: {str(path)!r} does not exist; expected a Nastran OP2 result file")
    mod = pynastran("op2.op2_geom")
    with quiet():
        try:
            return mod.read_op2_geom(str(path), debug=None, log=None)
        except Exception as exc:  # noqa: BLE001 - pyNastran raises many plain exception types on bad files
            raise InputError(f"op2_path: pyNastran could not read {str(path)!r}: {type(exc).__name__}: {exc}") from None


def _frames(res, grids: Sequence[int], bdf_path) -> tuple[dict, dict, str]:
    """({grid: (3, 3) CD axes rows in basic}, {grid: basic position [deck units]}, source)."""
    model = None
    source = "assumed basic"
    if bdf_path is not None:
        from .nastran_bdf import read_bdf

        model = read_bdf(bdf_path)
        source = "bdf"
    elif getattr(res, "nodes", None):
        model = res
        source = "op2 geometry"
    axes, pos = {}, {}
    if model is None:
        return axes, pos, source
    with quiet():
        for g in grids:
            node = model.nodes.get(int(g))
            if node is None:
                continue
            xyz = np.asarray(node.get_position(), float)
            pos[int(g)] = xyz
            cd = int(node.cd or 0)
            if cd:
                axes[int(g)] = _local_axes(model.coords[cd], xyz)
    return axes, pos, source


def _subcase(table: Mapping, what: str, request: str, subcase):
    if not table:
        raise InputError(f"op2: no {what} in the file; add {request} to the case control of the SOL 103 run")
    keys = list(table)
    if subcase is None:
        if len(keys) > 1:
            raise InputError(f"op2: {what} of several subcases {keys}; pass subcase=")
        return table[keys[0]]
    for k in keys:
        if k == subcase or (isinstance(k, tuple) and k[0] == subcase):
            return table[k]
    raise InputError(f"subcase: {subcase!r}; the OP2 {what} has subcases {keys}")


def _to_basic(data: np.ndarray, node_ids: np.ndarray, axes: Mapping) -> np.ndarray:
    """(n, n_nodes, 6) from CD frames to basic: v_basic = T^T v_local per node."""
    out = np.array(data, dtype=float)
    for j, g in enumerate(node_ids):
        t = axes.get(int(g))
        if t is not None:
            out[:, j, :3] = out[:, j, :3] @ t
            out[:, j, 3:] = out[:, j, 3:] @ t
    return out


def _modes_from(res, us: UnitSystem, grids, subcase, bdf_path) -> tuple[Op2Modes, object, dict, dict]:
    ev = _subcase(res.eigenvectors, "eigenvectors", "DISP(PLOT) = ALL", subcase)
    lam = np.asarray(ev.eigns, dtype=float)
    node_ids = np.asarray(ev.node_gridtype[:, 0], dtype=int)
    if grids is None:
        grids = tuple(int(g) for g in node_ids)
    index = {int(g): j for j, g in enumerate(node_ids)}
    missing = [g for g in grids if int(g) not in index]
    if missing:
        raise InputError(f"op2: the eigenvectors hold no GRID {missing[:10]} ({len(missing)} missing); the run wrote "
                         f"{len(node_ids)} grids: request them with DISP(PLOT) = ALL (or a SET holding them)")
    sel = [index[int(g)] for g in grids]
    axes, pos, source = _frames(res, list(grids), bdf_path)
    data = _to_basic(np.asarray(ev.data)[:, sel, :], np.asarray(grids), axes)
    gm = None
    if res.eigenvalues:
        tab = next(iter(res.eigenvalues.values()))
        gm = np.asarray(tab.generalized_mass, dtype=float)
        if gm.shape != lam.shape:
            gm = None
    # phi^T M phi = 1: translations [mass^-1/2], rotations [mass^-1/2 length^-1]
    scale = np.array([1.0] * 3 + [1.0 / us.length_m] * 3) / math.sqrt(us.mass_kg)
    shapes = data * scale
    if gm is not None:
        shapes = shapes / np.sqrt(np.where(gm > 0, gm, 1.0))[:, None, None]
    positions = None
    if all(int(g) in pos for g in grids):
        positions = np.array([pos[int(g)] for g in grids]) * us.length_m
    modes = Op2Modes(
        frequency_hz=np.sqrt(np.abs(lam)) / (2 * np.pi),
        eigenvalue=lam / us.time_s**2,
        mode_ids=np.asarray(ev.modes, dtype=int),
        grids=tuple(int(g) for g in grids),
        shapes=shapes,
        positions_m=positions,
        generalized_mass=gm,
        units=us.name,
        frames=source,
    )
    return modes, ev, axes, pos


def read_op2_modes(op2_path: str | os.PathLike, *, units: str, grids: Sequence[int] | None = None,
                   subcase: int | None = None, bdf_path: str | os.PathLike | None = None) -> Op2Modes:
    """Eigenvalues and eigenvectors of a SOL 103 OP2 in SI and the basic frame.

    Parameters
    ----------
    op2_path : path
    units : str
        The run's unit system (:data:`impmob_uq.fe.nastran_bdf.UNIT_SYSTEMS`).
    grids : sequence of int, optional
        GRIDs to read (default: all the file holds); a GRID the file lacks is an error naming
        the case-control request.
    subcase : int, optional
        Needed when the file holds several.
    bdf_path : path, optional
        The deck, for CD frames and positions when the OP2 has no geometry.
    """
    us = unit_system(units)
    res = _read(op2_path)
    return _modes_from(res, us, grids, subcase, bdf_path)[0]


# --------------------------------------------------------------------------- static compliance
#: a load component below this fraction of a subcase's largest is zero (float32 output)
LOAD_ZERO = 1e-6
#: largest relative asymmetry of G = U F^+ accepted (float32 output: ~1e-7; frames or units
#: mixed up: order 1)
G_ASYMMETRY = 1e-3


def read_op2_static_compliance(op2_path: str | os.PathLike, interface: Mapping[str, tuple], *, units: str,
                               bdf_path: str | os.PathLike | None = None) -> tuple[np.ndarray, list[str]]:
    """Static compliance G between the interface DOFs (Eq. 20) from a SOL 101 OP2 of unit loads.

    The run is the carrier's model held at its base, with one subcase per interface DOF
    (or any set of subcases whose loads span the interface DOFs), and ``DISP(PLOT) = ALL``,
    ``OLOAD(PLOT) = ALL`` in its case control. The applied loads (OLOAD) and displacements
    (OUGV1) of every subcase are turned to the basic frame (the GRIDs' CD frames from the OP2's
    geometry or ``bdf_path``) and to SI; the loads must act on the interface DOFs only. With
    F (n_dof x n_subcases) and U the same shape, U = G F, so G = U F^+ (least squares when there
    are more subcases than DOFs).

    Parameters
    ----------
    op2_path : path of the SOL 101 OP2
    interface : mapping ``{point name: (GRID id, dofs)}``, as for :func:`carrier_from_op2`
    units : str
        The run's unit system.
    bdf_path : path, optional

    Returns
    -------
    G : (n_dof, n_dof) [m/N, rad/(N m), m/(N m), rad/N], symmetric
        In the order of the DOF labels ``"<point>.<dof>"``.
    notes : list of str
    """
    us = unit_system(units)
    res = _read(op2_path)
    if not res.displacements:
        raise InputError("static_op2: no displacements in the file; add DISP(PLOT) = ALL to the case control of the "
                         "SOL 101 run")
    if not res.load_vectors:
        raise InputError("static_op2: no applied loads in the file; add OLOAD(PLOT) = ALL to the case control of the "
                         "SOL 101 run (they tell which interface DOF each subcase loads)")
    cols = []  # (grid, component 0..5) of every interface DOF
    for name, (grid, dofs) in interface.items():
        dofs = (dofs,) if isinstance(dofs, str) else tuple(dofs)
        cols += [(int(grid), DOF_NAMES.index(d)) for d in dofs]
    grids = list(dict.fromkeys(g for g, _ in cols))
    subcases = sorted(res.displacements)
    missing_loads = [sc for sc in subcases if sc not in res.load_vectors]
    if missing_loads:
        raise InputError(f"static_op2: subcases {missing_loads} have displacements but no OLOAD output; add "
                         "OLOAD(PLOT) = ALL above the subcases")
    # translations [length] -> m, rotations [rad]; forces [force] -> N, moments [force length] -> N m
    su = np.array([us.length_m] * 3 + [1.0] * 3)
    sf = np.array([us.force_n] * 3 + [us.force_n * us.length_m] * 3)
    u_cols, f_cols = [], []
    for sc in subcases:
        disp, load = res.displacements[sc], res.load_vectors[sc]
        d_nodes = np.asarray(disp.node_gridtype[:, 0], dtype=int)
        l_nodes = np.asarray(load.node_gridtype[:, 0], dtype=int)
        d_index = {int(g): j for j, g in enumerate(d_nodes)}
        absent = [g for g in grids if g not in d_index]
        if absent:
            raise InputError(f"static_op2: subcase {sc} holds no displacement of GRID {absent[:10]}; request them with "
                             "DISP(PLOT) = ALL (or a SET holding them)")
        axes, _, _ = _frames(res, sorted(set(grids) | {int(g) for g in l_nodes}), bdf_path)
        u = _to_basic(np.asarray(disp.data)[-1:, [d_index[g] for g in grids], :], np.asarray(grids), axes)[0] * su
        f = _to_basic(np.asarray(load.data)[-1:], l_nodes, axes)[0] * sf  # (n_nodes, 6), SI
        big = np.abs(f).max() if f.size else 0.0
        if big == 0.0:
            raise InputError(f"static_op2: subcase {sc} applies no load")
        on = set(cols)
        stray = [(int(g), k) for j, g in enumerate(l_nodes) for k in range(6)
                 if abs(f[j, k]) > LOAD_ZERO * big and (int(g), k) not in on]
        if stray:
            g, k = stray[0]
            raise InputError(f"static_op2: subcase {sc} loads GRID {g} {DOF_NAMES[k]} (basic frame), which is not an "
                             f"interface DOF ({len(stray)} such components); expected loads on the interface DOFs only")
        l_index = {int(g): j for j, g in enumerate(l_nodes)}
        f_cols.append([f[l_index[g], k] if g in l_index else 0.0 for g, k in cols])
        u_cols.append([u[grids.index(g), k] for g, k in cols])
    fm, um = np.array(f_cols).T, np.array(u_cols).T  # (n_dof, n_sub)
    sv = np.linalg.svd(fm, compute_uv=False)
    if fm.shape[1] < fm.shape[0] or sv[-1] <= 1e-9 * sv[0]:
        loaded = np.abs(fm).max(axis=1) > 0
        names = [f"{g}.{DOF_NAMES[k]}" for (g, k), on_ in zip(cols, loaded) if not on_]
        raise InputError(f"static_op2: the {fm.shape[1]} subcases' loads do not span the {fm.shape[0]} interface DOFs"
                         + (f" (never loaded: GRID.dof {names})" if names else " (loads not independent)")
                         + "; expected one subcase per interface DOF")
    g = um @ np.linalg.pinv(fm)
    asym = float(np.abs(g - g.T).max() / np.abs(g).max())
    if asym > G_ASYMMETRY:
        raise InputError(f"static_op2: the compliance U F^+ is not symmetric (relative asymmetry {asym:.3g}): the "
                         "loads or displacements are not in the frames read (pass bdf_path), or the run is not the "
                         "carrier's model held at its base")
    notes = [f"static compliance G of Eq. 20 from {Path(op2_path).name}: {fm.shape[1]} SOL 101 subcases, "
             f"relative asymmetry {asym:.2g} (symmetrized)"]
    return 0.5 * (g + g.T), notes


# --------------------------------------------------------------------------- carrier
def _rigid_vector(direction: str, x_m: np.ndarray | None, ref_m: np.ndarray) -> np.ndarray:
    """(n, 6) motion of points at x_m for a unit base motion along ``direction`` about ref_m."""
    k = DOF_NAMES.index(direction)
    n = 1 if x_m is None else len(x_m)
    out = np.zeros((n, 6))
    if k < 3:
        out[:, k] = 1.0
        return out
    axis = np.eye(3)[k - 3]
    out[:, k] = 1.0
    out[:, :3] = np.cross(axis, np.asarray(x_m) - ref_m)
    return out


def _matrix(res, name):
    mat = getattr(res, "matrices", {}).get(name)
    if mat is None:
        return None
    data = mat.data
    if hasattr(data, "toarray"):
        data = data.toarray()
    return np.asarray(data, dtype=float)


def carrier_from_op2(op2_path: str | os.PathLike, interface: Mapping[str, tuple], *, units: str,
                     max_frequency_hz: float | None = None, directions: Sequence[str] = ("x", "y", "z"),
                     base_reference_m=(0.0, 0.0, 0.0), damping=0.0, damping_model: str = "viscous",
                     mass_kg: float | None = None, wtmass: float = 1.0, subcase: int | None = None,
                     bdf_path: str | os.PathLike | None = None,
                     static_op2: str | os.PathLike | None = None) -> tuple[Carrier, Op2CarrierReport]:
    """Carrier at the interface GRIDs of a SOL 103 run held at its base (module docstring).

    Parameters
    ----------
    op2_path : path
    interface : mapping ``{point name: (GRID id, dofs)}``
        dofs among x, y, z, rx, ry, rz (basic frame); DOF labels are ``"<point>.<dof>"``.
    units : str
        The run's unit system (e.g. ``"in-lbf-s"``).
    max_frequency_hz : float [Hz], optional
        Keep the modes up to here (the file must hold a mode above it, else the band may be
        incomplete); default: every mode of the file.
    directions : base directions among x, y, z, rx, ry, rz
    base_reference_m : (3,) [m]
        The point base rotations turn about (SPC-force route; MEFFMASS uses its own reference).
    damping : float or (n_modes,) [-]
        Modal damping of the kept modes (an OP2 of modes holds none).
    damping_model : {"viscous", "hysteretic"}
    mass_kg : float [kg], optional
        The carrier's mass; checked against the file's when it holds one (a mismatch means the
        stated units are not the run's).
    wtmass : float
        PARAM,WTMASS of the run, used only to convert the grid point weight table's weight units.
    subcase : int, optional
    bdf_path : path, optional
        The deck, for CD frames and positions when the OP2 has no geometry.
    static_op2 : path, optional
        A SOL 101 OP2 of unit loads at the interface DOFs: the static compliance G of Eq. 20,
        so that the carrier has the residual of the truncated modes
        (:func:`read_op2_static_compliance`). Without it the carrier has no residual term.

    Returns
    -------
    carrier : Carrier
    report : Op2CarrierReport
    """
    us = unit_system(units)
    if not interface:
        raise InputError("interface: empty; expected {point: (grid, dofs)}")
    points = {}
    for name, spec in interface.items():
        try:
            grid, dofs = spec
            grid = int(grid)
        except (TypeError, ValueError):
            raise InputError(f"interface.{name}: {spec!r}; expected (GRID id, dofs tuple)") from None
        dofs = (dofs,) if isinstance(dofs, str) else tuple(dofs)
        bad = [d for d in dofs if d not in DOF_NAMES]
        if bad or not dofs:
            raise InputError(f"interface.{name}.dofs: {bad or dofs!r}; expected some of {DOF_NAMES}")
        points[str(name)] = (grid, dofs)
    directions = tuple(directions)
    bad = [d for d in directions if d not in DOF_NAMES]
    if bad or not directions:
        raise InputError(f"directions: {bad or directions!r}; expected some of {DOF_NAMES}")
    if damping_model not in DAMPING_MODELS:
        raise InputError(f"damping_model: {damping_model!r}; expected one of {DAMPING_MODELS}")
    ref = np.asarray(base_reference_m, dtype=float)
    notes: list[str] = []

    res = _read(op2_path)
    grids = tuple(dict.fromkeys(g for g, _ in points.values()))
    modes = _modes_from(res, us, grids, subcase, bdf_path)[0]
    if modes.frames == "assumed basic":
        notes.append("no geometry in the OP2 and no bdf_path: every GRID's CD frame is taken as basic")
    if modes.generalized_mass is None:
        notes.append("no eigenvalue table (LAMA): eigenvectors taken as mass-normalized (EIGRL NORM=MASS)")
    f = modes.frequency_hz
    n_file = f.size
    rigid = f < RIGID_FRACTION * f.max()
    if np.any(rigid):
        raise InputError(
            f"op2: {int(rigid.sum())} rigid-body mode(s) (below {RIGID_FRACTION * f.max():.3g} Hz): the run is of a "
            "free structure; a carrier is the structure held at its base (SPC on the launcher interface)")
    if max_frequency_hz is not None:
        if not (np.isfinite(max_frequency_hz) and max_frequency_hz > 0):
            raise InputError(f"max_frequency_hz: {max_frequency_hz!r}; expected > 0 Hz")
        if f.max() <= max_frequency_hz:
            raise InputError(
                f"max_frequency_hz: {max_frequency_hz:g} Hz, but the OP2's highest mode is {f.max():.6g} Hz: modes of "
                "the band may be missing; rerun with EIGRL V2 (or ND) above the top frequency")
        keep = f <= max_frequency_hz
    else:
        keep = np.ones(n_file, bool)
    if not np.any(keep):
        raise InputError(f"max_frequency_hz: {max_frequency_hz:g} Hz is below the first mode ({f.min():.6g} Hz)")
    needs_positions = any(d in ("rx", "ry", "rz") for d in directions)
    if needs_positions and modes.positions_m is None:
        raise InputError(f"directions: {directions} has rotations, which need the interface GRID positions: "
                         "pass bdf_path or write the geometry (PARAM,OGEOM,YES)")

    # participation factors (n_modes, n_dir) [kg^1/2 or kg^1/2 m]
    mpf = _matrix(res, "MPFACS")
    if mpf is not None:
        if mpf.shape[0] != 6 and mpf.shape[1] == 6:
            mpf = mpf.T
        if mpf.shape != (6, n_file):
            raise InputError(f"op2: MPFACS has shape {mpf.shape}; expected (6, {n_file})")
        rows = [DOF_NAMES.index(d) for d in directions]
        sc = np.array([math.sqrt(us.mass_kg)] * 3 + [math.sqrt(us.mass_kg) * us.length_m] * 3)
        lnr = (mpf * sc[:, None])[rows].T
        source = "MEFFMASS (MPFACS)"
        if needs_positions:
            notes.append("rotational participation factors from MEFFMASS are about its reference point "
                         "(PARAM,GRDPNT or the basic origin), not base_reference_m")
    elif res.spc_forces:
        sp = _subcase(res.spc_forces, "SPC forces", "SPCFORCES(PLOT) = ALL", subcase)
        sp_nodes = np.asarray(sp.node_gridtype[:, 0], dtype=int)
        q = np.asarray(sp.data, dtype=float)
        if q.shape[0] != n_file:
            raise InputError(f"op2: SPC forces of {q.shape[0]} modes, eigenvectors of {n_file}")
        held = np.flatnonzero(np.any(np.abs(q) > 0, axis=(0, 2)))
        if held.size == 0:
            raise InputError("op2: the SPC forces are zero for every mode: the run is not held at its base")
        sp_axes, sp_pos, _ = _frames(res, [int(g) for g in sp_nodes[held]], bdf_path)
        q = _to_basic(q[:, held, :], sp_nodes[held], sp_axes)  # deck units
        x_held = None
        if needs_positions:
            if not all(int(g) in sp_pos for g in sp_nodes[held]):
                raise InputError("directions: rotations need the positions of the held GRIDs: pass bdf_path or "
                                 "write the geometry (PARAM,OGEOM,YES)")
            x_held = np.array([sp_pos[int(g)] for g in sp_nodes[held]])
        lam = modes.eigenvalue * us.time_s**2  # deck units
        gm = modes.generalized_mass
        if gm is not None:
            q = q / np.sqrt(np.where(gm > 0, gm, 1.0))[:, None, None]
        lnr = np.zeros((n_file, len(directions)))
        ref_deck = ref / us.length_m
        for j, d in enumerate(directions):
            dr = _rigid_vector(d, x_held, ref_deck)
            if dr.shape[0] == 1:
                dr = np.broadcast_to(dr, (held.size, 6))
            lnr[:, j] = -np.einsum("mgk,gk->m", q, dr) / lam
        lnr = lnr * np.array([math.sqrt(us.mass_kg) * (1.0 if d in ("x", "y", "z") else us.length_m)
                              for d in directions])
        source = "SPC forces"
        notes.append("participation factors L = -q_n . D_r / lambda_n from the modes' constraint forces (every "
                     "held GRID must be in the SPCFORCES output)")
    else:
        raise InputError("op2: neither MEFFMASS output (MPFACS) nor SPC forces: add MEFFMASS(PLOT,PARTFAC) = YES or "
                         "SPCFORCES(PLOT) = ALL to the case control of the SOL 103 run")

    # carrier mass
    file_mass, file_source = None, ""
    rb = _matrix(res, "RBMASS")
    if rb is not None and rb.size >= 1:
        file_mass, file_source = float(rb.ravel()[0]) * us.mass_kg, "MEFFMASS rigid-body mass (RBMASS)"
    elif getattr(res, "grid_point_weight", None):
        gpw = next(iter(res.grid_point_weight.values()))
        file_mass = float(np.asarray(gpw.mass).ravel()[0]) * wtmass * us.mass_kg
        file_source = f"grid point weight generator (x WTMASS {wtmass:g})"
    if mass_kg is not None:
        mass_kg = float(mass_kg)
        if not (np.isfinite(mass_kg) and mass_kg > 0):
            raise InputError(f"mass_kg: {mass_kg!r}; expected > 0 kg")
        if file_mass is not None and abs(file_mass / mass_kg - 1) > 0.01:
            raise InputError(f"units: the OP2's mass in {us.name} is {file_mass:.6g} kg ({file_source}) but mass_kg is "
                             f"{mass_kg:.6g} kg: the stated units are not the run's")
        mass, mass_source = mass_kg, "given"
    elif file_mass is not None:
        mass, mass_source = file_mass, file_source
    else:
        raise InputError("op2: the carrier mass is not in the file; pass mass_kg or add MEFFMASS(PLOT) = YES "
                         "(RBMASS) or PARAM,GRDPNT,0 (grid point weight) to the run")
    meff_all = np.sum(lnr[:, [i for i, d in enumerate(directions) if d in ("x", "y", "z")]] ** 2, axis=0)
    if meff_all.size and np.max(meff_all) > 1.0001 * mass:
        raise InputError(f"units: the effective masses of the OP2's modes sum to {np.max(meff_all):.6g} kg, more than "
                         f"the carrier mass {mass:.6g} kg: the stated units ({us.name}) or the mass are not the run's")

    # interface DOFs
    labels, cols, phir = [], [], []
    for name, (grid, dofs) in points.items():
        gi = modes.grids.index(grid)
        for d in dofs:
            labels.append(f"{name}.{d}")
            cols.append((gi, DOF_NAMES.index(d)))
    shapes = np.stack([modes.shapes[:, gi, k] for gi, k in cols], axis=-1)
    for d in directions:
        row = []
        for name, (grid, dofs) in points.items():
            gi = modes.grids.index(grid)
            x = np.zeros((1, 3)) if modes.positions_m is None else modes.positions_m[gi][None, :]
            rv = _rigid_vector(d, x, ref)[0]
            row += [rv[DOF_NAMES.index(k)] for k in dofs]
        phir.append(row)
    eta = np.broadcast_to(np.asarray(damping, dtype=float), (n_file,))[keep] if np.ndim(damping) == 0 \
        else np.asarray(damping, dtype=float)
    if eta.shape != (int(keep.sum()),):
        raise InputError(f"damping: {np.shape(damping)} values; expected one or {int(keep.sum())} (the kept modes)")
    static = None
    if static_op2 is not None:
        static, more = read_op2_static_compliance(static_op2, points, units=units, bdf_path=bdf_path)
        notes += more
    carrier = Carrier(
        static_compliance=static,
        natural_frequency_hz=f[keep],
        damping=eta,
        mode_shapes=shapes[keep],
        participation=lnr[keep],
        rigid_shapes=np.array(phir),
        mass_kg=mass,
        damping_model=damping_model,
        dof_labels=tuple(labels),
        direction_labels=directions,
    )
    kept = {}
    for j, d in enumerate(directions):
        if d in ("x", "y", "z"):
            kept[d] = float(np.sum(lnr[keep, j] ** 2) / mass)
    report = Op2CarrierReport(
        op2=str(op2_path), units=us.name, grids={n: g for n, (g, _) in points.items()},
        n_modes=int(keep.sum()), n_modes_file=n_file, top_mode_file_hz=float(f.max()),
        max_frequency_hz=None if max_frequency_hz is None else float(max_frequency_hz),
        participation_source=source, mass_kg=mass, mass_source=mass_source, kept_fraction=kept,
        frames=modes.frames, notes=notes)
    if static is None:
        notes.append("no static compliance (static_op2): the carrier has no residual term (keep modes well above the "
                     "top frequency, or give a SOL 101 OP2 of unit loads at the interface DOFs)")
    return carrier, report
