"""Nastran bulk data (BDF) -> CalculiX model deck, through pyNastran.

:func:`convert_bdf` reads a Nastran deck with pyNastran (INCLUDEs, small/large/free field and
continuations come with it) and writes a CalculiX ``.inp`` holding the *model* only (nodes,
elements, materials, sections, constraints; no ``*STEP``), in SI units, ready for the deck
carrier builder (:mod:`impmob_uq.fe.user_deck`) or a hand-written analysis.

Ids: GRID ids are the CalculiX node ids and element ids the element ids, so interface points are
named by GRID id; every GRID is in the node set ``NGRID``, the grid of CONM2 ``eid`` in
``CONM2_<eid>``; the shells, bars and rods are in the element set ``ESTRUCT`` (for body loads). Helper nodes (beam mid-nodes, CONM2 point-mass clusters, rigid-body rotation
nodes, bar offset ends and pinned ends, link and arm nodes) get ids above the largest GRID id
and are listed in ``NAUX``.

Card mapping (the deck's units are stated by the user; PARAM,WTMASS multiplies every mass term):

==================  =====================================================================
Nastran             CalculiX
==================  =====================================================================
GRID (CP, CD, PS)   ``*NODE`` at the basic-frame position; PS -> ``*BOUNDARY``. The CD
                    frame is the frame of SPC components: a node with a partial SPC in a
                    non-basic CD gets a ``*TRANSFORM`` (TYPE=R, the CD axes at the node).
                    CELAS springs on a node with a non-basic CD are refused. Results
                    (``*NODE PRINT``) stay in the basic frame for every other node.
CQUAD4 / CTRIA3     S4 / S3 (never S4R: it hourglasses). Element thicknesses T1..Ti equal.
PSHELL              ``*SHELL SECTION`` (thickness); NSM added to the section's density. With
                    12I/T^3 != 1 (a sandwich) or a MID2 of another modulus: the homogeneous
                    shell with the same membrane and bending stiffness and mass (t = T sqrt(b),
                    E = E1 / sqrt(b), b = 12I/T^3 E2 / E1). MID1 = MID2 a MAT8, or a CQUAD4/
                    CTRIA3 ZOFFS: as a one-ply PCOMP (a sandwich PSHELL with ZOFFS is refused).
PCOMP, MAT8         one S4/S3 per ply on the same GRIDs (``*SHELL SECTION`` with the ply's
                    OFFSET and an ``*ORIENTATION`` of its fibre axes; equal neighbours merged):
                    plies, Z0, NSM, LAM blank/SYM (MEM, BEND, SMEAR, SMCORE refused), THETA or
                    MCID of the element. MAT8 -> engineering constants with E3 = E2,
                    nu13 = nu23 = 0, G13 = G1Z, G23 = G2Z (blank: G12). CalculiX's
                    ``COMPOSITE`` is not used (S8R only, and it fails beside MASS, SPRING and
                    T3D2 elements). Measured limits in :mod:`impmob_uq.fe.nastran_laminate`.
CBAR / CBEAM        B32R (a mid-node is added) with ``*BEAM SECTION``; PBARL/PBEAML BAR ->
PBAR(L) PBEAM(L)    RECT, ROD -> CIRC (diameters), TUBE -> PIPE, BOX -> BOX (checked against pyNastran's
                    I1, I2); PBAR/PBEAM -> the RECT with the same I1, I2 and the density
                    scaled to the bar's mass per length (axial and torsional stiffness are
                    then those of that rectangle: a note says so). CalculiX expands beams to
                    bricks, so only these sections exist (general sections are static-only).
                    Offsets WA/WB (OFFT G/B/O): the bar between the offset ends, each tied to
                    its grid by a stiff massless B32R link (CalculiX's ``*RIGID BODY`` and
                    ``*EQUATION`` leave beam rotations out); the offset bar's material is then
                    E, nu = 0, G = E/(2(1+nu)) in its own axes (with nu > 0 the knots at the
                    link ran 7.5 % stiff). Pin flags PA/PB: a coincident end node tied by
                    ``*EQUATION`` on the kept translations (element axes) and, through stiff
                    arms on both nodes (as for rotational springs), on the kept rotations.
                    CBEAM SA/SB refused.
CROD / CONROD       T3D2 with the area (torsion J ignored: trusses carry no torsion).
CELAS1 / CELAS2     SPRING2 (SPRING1 when grounded). Rotational components 4..6 (springs and
                    MPCs on rotations of beam and shell nodes do not act in CalculiX,
                    measured): on a grid of an RBE2 (CM with 1, 2, 3) a SPRING on the rigid
                    body's ROT NODE (its translations are the body's rotations); on a shell
                    or beam grid a stiff massless B32R arm through the grid along the next
                    basic axis, whose ends' relative motion an ``*EQUATION`` hands to a
                    helper node that carries the spring; elsewhere refused.
CBUSH               one SPRING2/SPRING1 per non-zero K1..K6 when the element axes are the
                    basic axes (up to order and sign), on grids of any CD (not with a
                    partial SPC in it); K4..K6 as for CELAS.
CONM2               a MASS element on the grid (no offset, no inertia); otherwise a rigid
                    cluster of six point masses with the same mass, centre of gravity and
                    inertia tensor, tied to the grid's rigid element (RBE2 -> the rigid
                    body, RBE3 -> the same weighted-average equations as the reference);
                    on a plain shell or beam grid a ``*RIGID BODY`` over the cluster and the
                    four ends of two stiff massless B32R arms through the grid (along y and
                    z; the knot with the grid's elements carries its rotations: a tip mass
                    with offset and inertia on a cantilever is Euler-Bernoulli's within
                    0.05 % of the beam's own error); on a grid without rotations refused
                    (an RBE2/RBE3, or the CONM2 as a unit).
RBE2                ``*RIGID BODY`` (REF NODE = independent grid) when CM holds 1, 2, 3;
                    other CM: ``*EQUATION`` for coincident grids.
RBE3                ``*EQUATION``: the reference translations (REFC 1, 2, 3) are the rows of
                    the weighted least-squares rigid fit of the dependent translations
                    (Nastran's RBE3 definition); zero-stiffness SPRING1s make the reference a
                    node of an element (CalculiX's matrix pattern; an interface point). UM
                    (translations, REFC within 123): the same equations solved for the UM
                    components.
SPC / SPC1 / SPCADD ``*BOUNDARY`` for the set the case control selects (enforced values
                    are modal-analysis zeros).
MAT1                ``*ELASTIC`` (E, nu; G from them), ``*DENSITY``; as a ply: engineering
                    constants E, E, E, nu, 0, 0, G, G, G.
==================  =====================================================================

Cards that do not define the structure (loads, enforced motion, tables, output and solution
requests, thermal materials, ...) are counted in :attr:`BdfConversion.skipped` with a note; any
other card raises one :class:`BdfCardError` listing every unsupported card with its count.

Measured limits (CalculiX 2.20) a reader of a converted deck should know: S3 locks in bending
(a simply supported plate on CTRIA3s ran 3.6x the quads' first frequency on 16 x 12 x 2
triangles, 2.2x on 32 x 24 x 2); a CBAR whose grid is also a shell grid (a knot) with nu > 0
runs about 7.5 % stiff in bending (a stiffener on a strip: +7.6 %, exact with nu = 0), so
offset bars and bars on shell grids get the nu = 0 material in their own axes (E and G kept);
a ``*RIGID BODY`` ties the translations of its shell and
beam members, not their rotations, so an RBE2 on one grid or on collinear shell grids is a
hinge about that line.
"""

from __future__ import annotations

import math
import os
from collections import Counter, defaultdict
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..io.nastran import pynastran, quiet

__all__ = [
    "SKIPPED_CARDS",
    "SUPPORTED_CARDS",
    "UNIT_SYSTEMS",
    "BdfCardError",
    "BdfConversion",
    "UnitSystem",
    "convert_bdf",
    "unit_system",
]

_LBF_N = 4.4482216152605
_IN_M = 0.0254


@dataclass(frozen=True)
class UnitSystem:
    """A consistent Nastran unit system: length, force and time, the mass unit follows.

    Attributes
    ----------
    name : str
    length_m : float [m]
        One length unit in metres.
    force_n : float [N]
        One force unit in newtons.
    time_s : float [s]
        One time unit in seconds.
    """

    name: str
    length_m: float
    force_n: float
    time_s: float = 1.0

    @property
    def mass_kg(self) -> float:
        """One (consistent) mass unit, force * time^2 / length, in kg."""
        return self.force_n * self.time_s**2 / self.length_m

    @property
    def stress_pa(self) -> float:
        return self.force_n / self.length_m**2

    @property
    def density_kg_m3(self) -> float:
        return self.mass_kg / self.length_m**3


#: the unit systems a deck can state (names as analysts write them)
UNIT_SYSTEMS: dict[str, UnitSystem] = {
    "m-N-s": UnitSystem("m-N-s", 1.0, 1.0),
    "m-N-kg-s": UnitSystem("m-N-kg-s", 1.0, 1.0),
    "mm-N-s": UnitSystem("mm-N-s", 1e-3, 1.0),
    "mm-N-t": UnitSystem("mm-N-t", 1e-3, 1.0),
    "mm-N-t-s": UnitSystem("mm-N-t-s", 1e-3, 1.0),
    "in-lbf-s": UnitSystem("in-lbf-s", _IN_M, _LBF_N),
    "ft-lbf-s": UnitSystem("ft-lbf-s", 12 * _IN_M, _LBF_N),
}


def unit_system(units: str) -> UnitSystem:
    """The :class:`UnitSystem` named ``units``; :class:`InputError` naming the known ones."""
    if isinstance(units, UnitSystem):
        return units
    key = str(units).strip()
    for name, us in UNIT_SYSTEMS.items():
        if name.lower() == key.lower():
            return us
    raise InputError(f"units: {units!r}; expected one of {sorted(UNIT_SYSTEMS)} (length-force-time of the deck; "
                     "PARAM,WTMASS in the deck is applied on top)")


class BdfCardError(InputError):
    """Cards of the deck that define the structure but that the converter does not translate."""


#: cards that carry no stiffness or mass of the structure: skipped, counted in a note
SKIPPED_CARDS = frozenset(["ENDDATA", "PARAM", "EIGRL", "EIGR", "EIGB", "EIGC", "EIGRL", "EIGP", "FREQ", "FREQ1", "FREQ2", "FREQ3", "FREQ4", "FREQ5", "TABLED1", "TABLED2", "TABLED3", "TABLED4", "TABLEM1", "TABLEM2", "TABLEM3", "TABLEM4", "TABDMP1", "TABRND1", "TABRNDG", "RANDPS", "RANDT1", "RLOAD1", "RLOAD2", "TLOAD1", "TLOAD2", "DAREA", "DLOAD", "LOAD", "FORCE", "FORCE1", "FORCE2", "MOMENT", "MOMENT1", "MOMENT2", "PLOAD", "PLOAD1", "PLOAD2", "PLOAD4", "GRAV", "ACCEL", "ACCEL1", "SPCD", "DPHASE", "DELAY", "TEMP", "TEMPD", "TEMPP1", "MAT4", "MAT5", "NLPARM", "NLPCI", "TSTEP", "TSTEPNL", "PLOTEL", "SUPORT", "SUPORT1", "DTI", "DOPTPRM", "DESVAR", "DRESP1", "DRESP2", "DCONSTR", "DVPREL1", "DVPREL2", "DEQATN", "MONPNT1", "MONPNT2", "MONPNT3", "USET", "USET1", "SET1", "SET3", "SEQGP", "EPOINT"])

#: cards the converter translates
SUPPORTED_CARDS = frozenset(["GRID", "CQUAD4", "CTRIA3", "PSHELL", "PCOMP", "MAT8", "CBAR", "CBEAM", "PBAR", "PBARL", "PBEAM", "PBEAML", "CROD", "CONROD", "PROD", "CELAS1", "CELAS2", "PELAS", "CBUSH", "PBUSH", "CONM2", "RBE2", "RBE3", "SPC", "SPC1", "SPCADD", "MAT1", "CORD1R", "CORD1C", "CORD1S", "CORD2R", "CORD2C", "CORD2S"])


@dataclass
class BdfConversion:
    """What :func:`convert_bdf` wrote and what it found.

    Attributes
    ----------
    inp_path : Path
        The CalculiX model deck written (SI: m, N, kg, s; no ``*STEP``).
    units : str
        The deck's unit system as stated.
    wtmass : float
        PARAM,WTMASS of the deck (1.0 when absent).
    skipped : dict {card: count}
        Non-structural cards that were skipped.
    notes : list of str
        What the conversion did that a reader should know (skipped cards, approximations).
    conm2 : list of (eid, grid, mass_kg, position_m (3,), inertia_kg_m2 (3, 3))
        The CONM2 masses [kg] at their centre of gravity [m, basic frame] with their inertia
        tensor about that centre [kg m^2, basic frame].
    mass_kg : float
        Total mass of the converted model [kg]: elements (density, NSM) and CONM2s (unless
        skipped).
    structural_mass_kg : float
        Mass of the elements alone [kg].
    grid_ids : tuple of int
        GRID ids (CalculiX node ids).
    grid_positions_m : array (n_grid, 3) [m]
        Their positions in the basic frame (same order as ``grid_ids``).
    constrained : dict {grid: "123456"-like str}
        Components held by SPC/SPC1/GRID PS (in each grid's CD frame).
    element_counts : dict {CalculiX type: count}
    first_aux_node : int
        First helper node id (all helper nodes are >= it).
    """

    inp_path: Path
    units: str
    wtmass: float
    skipped: dict
    notes: list
    conm2: list
    mass_kg: float
    structural_mass_kg: float
    grid_ids: tuple
    grid_positions_m: np.ndarray
    constrained: dict
    element_counts: dict
    first_aux_node: int
    cards: dict = field(default_factory=dict)

    def grid_position_m(self, grid: int) -> np.ndarray:
        """Position of GRID ``grid`` [m, basic frame]."""
        try:
            i = self.grid_ids.index(int(grid))
        except ValueError:
            raise InputError(f"grid: {grid!r} is not a GRID of the deck") from None
        return self.grid_positions_m[i]


# --------------------------------------------------------------------------- helpers
def _fmt(x: float) -> str:
    """A float CalculiX reads as a float: always with a decimal point (``*SPRING`` takes
    ``40000`` or ``1e+12`` for a DOF line)."""
    s = f"{float(x):.12g}"
    if "." in s or "n" in s:
        return s
    if "e" in s:
        m, e = s.split("e")
        return f"{m}.e{e}"
    return s + "."


def _skew(r: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -r[2], r[1]], [r[2], 0.0, -r[0]], [-r[1], r[0], 0.0]])


def _local_axes(coord, xyz_basic: np.ndarray) -> np.ndarray:
    """Rows: the frame's unit axes (1, 2, 3) at the basic point ``xyz_basic`` (R, C or S frame)."""
    beta = np.asarray(coord.beta(), dtype=float)  # rows i, j, k in basic
    if coord.Type == "R":
        return beta
    p = (np.asarray(xyz_basic, float) - np.asarray(coord.origin, float)) @ beta.T
    if coord.Type == "C":
        th = math.atan2(p[1], p[0])
        loc = np.array([[math.cos(th), math.sin(th), 0.0], [-math.sin(th), math.cos(th), 0.0], [0.0, 0.0, 1.0]])
    else:  # spherical: R, theta from the k axis, phi about it
        r = np.linalg.norm(p)
        th = math.acos(p[2] / r) if r > 0 else 0.0
        ph = math.atan2(p[1], p[0])
        loc = np.array([
            [math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)],
            [math.cos(th) * math.cos(ph), math.cos(th) * math.sin(ph), -math.sin(th)],
            [-math.sin(ph), math.cos(ph), 0.0],
        ])
    return loc @ beta


def _components(c) -> str:
    s = "" if c is None else str(c).strip()
    if s in ("", "0"):
        return ""
    return "".join(sorted(set(s)))


def _cluster(mass: float, inertia: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """Six equal point masses at +-a_i on the principal axes with the given mass and inertia
    tensor about their centre (offsets [m], masses [kg]); one point when the inertia is zero."""
    if not np.any(np.abs(inertia) > 0):
        return [(np.zeros(3), mass)]
    ev, vec = np.linalg.eigh(0.5 * (inertia + inertia.T))
    tot = ev.sum()
    second = 0.5 * tot - ev  # second moments S_i = (I_j + I_k - I_i) / 2 = sum m x_i^2
    scale = max(abs(tot), 1e-300)
    if np.any(second < -1e-9 * scale) or np.any(ev < -1e-9 * scale):
        raise InputError(f"CONM2 inertia: principal moments {ev.tolist()} are not those of a body (each must be "
                         "positive and at most the sum of the other two)")
    a = np.sqrt(np.maximum(second, 0.0) * 3.0 / mass)
    pts = []
    for i in range(3):
        for sgn in (1.0, -1.0):
            pts.append((sgn * a[i] * vec[:, i], mass / 6.0))
    return pts


def _lines(keyword: str, rows, per_line: int = 8) -> list[str]:
    out = [keyword]
    for row in rows:
        out.append(", ".join(str(v) for v in row))
    return out


def _rref_rows(m: np.ndarray) -> list[tuple[np.ndarray, int]]:
    """Rows of the reduced row echelon form of ``m`` (k, 3) with their pivot columns: each row
    has 1 in its pivot column and 0 in the other rows' pivots (distinct eliminated DOFs)."""
    a = np.array(m, float).reshape(-1, 3)
    out, cols = [], []
    for i in range(a.shape[0]):
        row = a[i].copy()
        for r, c in zip(out, cols):
            row = row - row[c] * r
        j = int(np.argmax(np.abs(row)))
        if abs(row[j]) <= 1e-12:
            continue
        row = row / row[j]
        out = [r - r[j] * row for r in out]
        out.append(row)
        cols.append(j)
    return list(zip(out, cols))


def _equation_lines(terms: list[tuple[int, int, float]]) -> list[str]:
    """``*EQUATION`` block for sum coef * u(node, dof) = 0 (first term is the eliminated DOF)."""
    out = [str(len(terms))]
    for k in range(0, len(terms), 4):
        out.append(", ".join(f"{n}, {d}, {_fmt(c)}" for n, d, c in terms[k:k + 4]))
    return out


# --------------------------------------------------------------------------- converter
class _Converter:
    #: modulus of the stiff massless arms (rotational springs, CONM2 on shell or beam grids), x the deck's largest
    arm_modulus_factor = 1e3

    def __init__(self, model, us: UnitSystem, source: str):
        self.m = model
        self.us = us
        self.source = source
        self.notes: list[str] = []
        self.unsupported: Counter = Counter()
        self.problems: list[str] = []
        w = model.params.get("WTMASS")
        self.wtmass = float(w.values[0]) if w is not None else 1.0
        self.L = us.length_m
        self.mass_unit = us.mass_kg * self.wtmass
        self.nodes_out: dict[int, np.ndarray] = {}
        self.aux_nodes: dict[int, np.ndarray] = {}
        self.next_node = (max(model.nodes) if model.nodes else 0) + 1
        self.first_aux = self.next_node
        self.blocks: list[str] = []
        self.materials: dict[str, tuple] = {}
        self.elem_counts: Counter = Counter()
        self.rot_nodes: set[int] = set()  # grids that carry rotations in CalculiX (shells, beams)
        self.structural_mass = 0.0
        self.rigid_sets: dict[int, list[int]] = {}  # RBE2 eid -> member nodes (incl. clusters)
        self.rbe2_of_grid: dict[int, int] = {}
        self.rbe3_of_ref: dict[int, int] = {}
        self.rbe3_fit: dict[int, tuple] = {}
        self.conm2_out: list = []
        self.equations: list[list[str]] = []
        self.rigid_lines: list[str] = []
        self.rbe2_ref_rot: dict[int, int] = {}
        self._elsets: set[str] = set()
        self.pattern_nodes: set[int] = set()
        self.laminate_nodes: set[int] = set()  # grids of stacked ply shells
        self.bush_nodes: set[int] = set()  # grids of CBUSH springs
        self.rot_arms: dict[tuple, tuple] = {}  # (grid, rotation component) -> (helper node, DOF)
        self.arms: dict[tuple, tuple] = {}  # (node, basic axis) -> (P+, P-, c, r) of its rotation arm
        self.conm2_bodies: dict[int, list] = {}  # shell/beam grid -> rigid body members carrying its CONM2 masses
        self.extra_boundary: list[str] = []  # *BOUNDARY lines of helper nodes
        self.rbe2_rot: dict[int, int] = {}  # RBE2 eid -> its rotation node, made early for a rotational spring
        self.ply_materials: dict = {}  # name -> nastran_laminate.PlyMaterial
        self.orientations: dict[tuple, str] = {}  # (a, b) -> name
        self.struct_eids: list[int] = []  # shells, bars, rods: the ESTRUCT element set
        self.written_eids: set[int] = set(model.elements) - {e for e, el in model.elements.items()
                                                             if el.type in ("CELAS1", "CELAS2", "CBUSH")}
        self.next_eid = max(list(model.elements) + list(model.masses) + list(model.rigid_elements) + [0]) + 1

    # ----------------------------------------------------------------- basics
    def aux(self, xyz_m) -> int:
        nid = self.next_node
        self.next_node += 1
        self.aux_nodes[nid] = np.asarray(xyz_m, float)
        return nid

    def pos(self, nid: int) -> np.ndarray:
        if nid in self.nodes_out:
            return self.nodes_out[nid]
        if nid in self.aux_nodes:
            return self.aux_nodes[nid]
        raise InputError(f"GRID {nid}: referenced but not defined in the deck")

    def cd(self, nid: int) -> int:
        node = self.m.nodes.get(nid)
        return int(node.cd or 0) if node is not None else 0

    def _mat1(self, mid: int):
        mat = self.m.materials.get(mid)
        if mat is None:
            raise InputError(f"material {mid}: referenced but not defined")
        if mat.type != "MAT1":
            raise BdfCardError(f"material {mid} is a {mat.type}; the converter translates MAT1 only")
        return mat

    def material(self, mid: int, extra_mass_per_volume: float = 0.0, rho_scale: float = 1.0,
                 e_scale: float = 1.0) -> str:
        """Name of a CalculiX material for MAT1 ``mid`` with its density (and modulus) adjusted (SI)."""
        mat = self._mat1(mid)
        e = mat.e
        nu = mat.nu
        if e is None or e <= 0:
            raise InputError(f"MAT1 {mid}: E = {e!r}; expected > 0")
        if nu is None:
            nu = e / (2 * mat.g) - 1.0
        rho = (mat.rho or 0.0) * self.mass_unit / self.L**3
        rho = rho * rho_scale + extra_mass_per_volume
        key = (mid, round(rho, 12), round(e_scale, 12))
        for name, k in self.materials.items():
            if k[0] == key:
                return name
        same = sum(1 for k in self.materials.values() if k[0][0] == mid)
        name = f"M{mid}" if same == 0 else f"M{mid}_{same + 1}"
        self.materials[name] = (key, e * e_scale * self.us.stress_pa, nu, rho)
        if mat.ge:
            self._note_once("MAT1 GE (structural damping) is not converted; damping is set by the study")
        return name

    def _note_once(self, text: str) -> None:
        if text not in self.notes:
            self.notes.append(text)

    # ----------------------------------------------------------------- cards
    def scan_cards(self) -> dict:
        skipped = {}
        for card, count in sorted(self.m.card_count.items()):
            if card in SUPPORTED_CARDS:
                continue
            if card in SKIPPED_CARDS:
                skipped[card] = count
            else:
                self.unsupported[card] += count
        if self.unsupported:
            listing = ", ".join(f"{c} x{n}" for c, n in sorted(self.unsupported.items()))
            raise BdfCardError(
                f"{self.source}: structural cards the Nastran -> CalculiX converter does not translate: {listing}; "
                f"supported: {' '.join(sorted(SUPPORTED_CARDS))} (non-structural cards are skipped)")
        coup = self.m.params.get("COUPMASS")
        if coup is None or int(coup.values[0]) <= 0:
            self.notes.append("masses: CalculiX's element masses are consistent, Nastran's are lumped without "
                              "PARAM,COUPMASS,1 (a source of small frequency differences)")
        if skipped:
            self.notes.append("skipped (no stiffness or mass): " + ", ".join(f"{c} x{n}" for c, n in skipped.items()))
        return skipped

    def grids(self) -> None:
        for nid in sorted(self.m.nodes):
            node = self.m.nodes[nid]
            self.nodes_out[nid] = np.asarray(node.get_position(), float) * self.L
        if any(self.cd(n) for n in self.m.nodes):
            self._note_once("GRID CD frames: SPC components are applied in them (*TRANSFORM); node output stays "
                            "in the basic frame")

    def shells(self) -> None:
        groups: dict[tuple, list] = defaultdict(list)
        laminates: list = []
        for eid in sorted(self.m.elements):
            el = self.m.elements[eid]
            if el.type not in ("CQUAD4", "CTRIA3"):
                continue
            prop = self.m.properties.get(el.pid)
            if prop is None or prop.type not in ("PSHELL", "PCOMP"):
                raise BdfCardError(f"{el.type} {eid}: property {el.pid} is {getattr(prop, 'type', 'missing')}; "
                                   "expected a PSHELL or PCOMP")
            nn = 4 if el.type == "CQUAD4" else 3
            ts = [getattr(el, f"T{i + 1}") for i in range(nn)]
            t = prop.t if prop.type == "PSHELL" else None
            given = [x for x in ts if x is not None and x != -1.0]
            if given and prop.type == "PCOMP":
                raise BdfCardError(f"{el.type} {eid}: corner thicknesses {ts} on PCOMP {el.pid}; expected blank (the "
                                   "plies give the thickness)")
            if given:
                if getattr(el, "tflag", 0):
                    raise BdfCardError(f"{el.type} {eid}: TFLAG = 1 (relative thicknesses) is not converted")
                if len(given) != nn or max(given) - min(given) > 1e-9 * max(abs(v) for v in given):
                    raise BdfCardError(f"{el.type} {eid}: corner thicknesses {ts}; the converter needs one thickness "
                                       "per element")
                t = given[0]
            zoff = float(el.zoffset or 0.0)  # the material angle THETA/MCID is irrelevant for an isotropic MAT1
            if self._is_laminate(prop, zoff):
                laminates.append((el, t, zoff))
                continue
            groups[(el.pid, el.type, round(float(t), 14), round(zoff, 14))].append(el)
        if laminates:
            self.laminates(laminates)
        for (pid, etype, t, zoff), els in groups.items():
            prop = self.m.properties[pid]
            if prop.mid1 is None:
                raise BdfCardError(f"PSHELL {pid}: no MID1 (membrane material); a bending-only shell is not converted")
            if prop.mid2 is None or prop.mid2 == -1:
                raise BdfCardError(f"PSHELL {pid}: MID2 = {prop.mid2!r} (no bending stiffness, or plane strain); the "
                                   "converter needs a bending material")
            if prop.mid4 is not None:
                raise BdfCardError(f"PSHELL {pid}: MID4 (membrane-bending coupling) is not converted")
            # bending stiffness over membrane stiffness, relative to a homogeneous plate of thickness T
            e1, e2 = (self._mat1(m).e for m in (prop.mid1, prop.mid2))
            bend = float(prop.twelveIt3 if prop.twelveIt3 is not None else 1.0) * e2 / e1
            if bend <= 0:
                raise BdfCardError(f"PSHELL {pid}: 12I/T^3 = {prop.twelveIt3!r}; expected > 0")
            scale = math.sqrt(bend)  # equivalent shell: t_eq = T sqrt(b), E_eq = E1 / sqrt(b)
            if abs(bend - 1.0) > 1e-9:
                self._note_once(f"PSHELL {pid}: 12I/T^3 = {prop.twelveIt3:g} with MID2 = {prop.mid2} -> the equivalent "
                                f"homogeneous shell with the same membrane and bending stiffness and mass "
                                f"(t = {scale:.4g} T, E = E1 / {scale:.4g}; Poisson's ratio of MID1)")
            t_m = t * self.L * scale
            nsm = float(prop.nsm or 0.0) * self.mass_unit / self.L**2
            rho1 = (self._mat1(prop.mid1).rho or 0.0) * self.mass_unit / self.L**3
            mat = self.material(prop.mid1, rho_scale=0.0, e_scale=1.0 / scale,
                                extra_mass_per_volume=(rho1 * t * self.L + nsm) / t_m)
            rho = self.materials[mat][3]
            ctype = "S4" if etype == "CQUAD4" else "S3"
            nn = 4 if etype == "CQUAD4" else 3
            elset = self._unique_elset(f"P{pid}_{ctype}")
            rows = []
            for el in els:
                nodes = [int(n) for n in el.node_ids]
                rows.append([el.eid] + nodes)
                self.struct_eids.append(el.eid)
                self.rot_nodes.update(nodes)
                xs = np.array([self.pos(n) for n in nodes])
                if nn == 4:
                    area = 0.5 * np.linalg.norm(np.cross(xs[2] - xs[0], xs[3] - xs[1]))
                else:
                    area = 0.5 * np.linalg.norm(np.cross(xs[1] - xs[0], xs[2] - xs[0]))
                self.structural_mass += area * rho * t_m
            self.elem_counts[ctype] += len(rows)
            self.blocks.append("\n".join(_lines(f"*ELEMENT, TYPE={ctype}, ELSET={elset}", rows)))
            self.blocks.append(f"*SHELL SECTION, ELSET={elset}, MATERIAL={mat}\n{_fmt(t_m)}")
        if groups:
            self._note_once("PSHELL: CQUAD4 -> S4, CTRIA3 -> S3 (CalculiX expands them to bricks: transverse shear "
                            "flexibility is included whatever MID3 says)")

    def _is_laminate(self, prop, zoff: float) -> bool:
        """A PCOMP, a PSHELL of MAT8 or a homogeneous PSHELL with ZOFFS: stacked layers
        (:mod:`impmob_uq.fe.nastran_laminate`); a sandwich PSHELL with ZOFFS is refused."""
        if prop.type == "PCOMP":
            return True
        mat1 = self.m.materials.get(prop.mid1) if prop.mid1 is not None else None
        ortho = mat1 is not None and mat1.type == "MAT8"
        if not ortho and zoff == 0:
            return False
        homogeneous = (prop.mid2 == prop.mid1 and prop.mid4 is None
                       and abs(float(prop.twelveIt3 if prop.twelveIt3 is not None else 1.0) - 1.0) <= 1e-12)
        if not homogeneous:
            what = "a MAT8 MID1" if ortho else f"ZOFFS = {zoff:g}"
            raise BdfCardError(f"PSHELL {prop.pid}: {what} with MID2 = {prop.mid2!r}, 12I/T^3 = {prop.twelveIt3!r}, "
                               f"MID4 = {prop.mid4!r}; the converter needs MID2 = MID1, 12I/T^3 = 1 and no MID4 there "
                               "(or a PCOMP)")
        return True

    def laminates(self, items) -> None:
        """PCOMP / MAT8 / offset shells: one S4/S3 element per layer on the same GRIDs, each
        with its material, thickness, OFFSET and ply axes (see :mod:`.nastran_laminate`)."""
        from . import nastran_laminate as lam

        groups: dict[tuple, list] = defaultdict(list)
        for el, t, zoff in items:
            prop = self.m.properties[el.pid]
            if prop.type == "PCOMP":
                layers, z0, total = lam.laminate_layers(prop)
                if float(prop.ge or 0.0):
                    self._note_once("PCOMP GE (structural damping) is not converted; damping is set by the study")
            else:
                total = float(t)
                if total <= 0:
                    raise InputError(f"PSHELL {prop.pid}: T = {t!r}; expected > 0")
                layers = [lam.Layer(int(prop.mid1), 0.5 * total, 0.0)] * 2
                z0 = -0.5 * total
            nsm_rho = float(prop.nsm or 0.0) * self.mass_unit / self.L**2 / (total * self.L)
            nodes = [int(n) for n in el.node_ids]
            xs = np.array([self.pos(n) for n in nodes])
            normal, xmat = lam.shell_frame(xs, el.theta_mcid, self.m.coords, el.eid)
            if len(nodes) == 4:
                area = 0.5 * np.linalg.norm(np.cross(xs[2] - xs[0], xs[3] - xs[1]))
            else:
                area = 0.5 * np.linalg.norm(np.cross(xs[1] - xs[0], xs[2] - xs[0]))
            ctype = "S4" if len(nodes) == 4 else "S3"
            z = (z0 + zoff) * self.L  # bottom surface along the normal [m]
            for k, layer in enumerate(layers):
                t_m = layer.t * self.L
                zc = z + 0.5 * t_m
                z += t_m
                mat = self.ply_material(layer.mid, nsm_rho)
                ori = self.orientation(*lam.ply_axes(normal, xmat, layer.theta_deg))
                eid = el.eid if k == 0 else self.take_eid(None)
                key = (el.pid, ctype, k, mat, ori, round(t_m, 15), round(-zc / t_m, 12))
                groups[key].append([eid] + nodes)
                self.struct_eids.append(eid)
                self.structural_mass += area * t_m * self.ply_materials[mat].rho
            self.rot_nodes.update(nodes)
            self.laminate_nodes.update(nodes)
        for (pid, ctype, k, mat, ori, t_m, offset), rows in groups.items():
            elset = self._unique_elset(f"P{pid}_L{k + 1}_{ctype}")
            self.elem_counts[ctype] += len(rows)
            self.blocks.append("\n".join(_lines(f"*ELEMENT, TYPE={ctype}, ELSET={elset}", rows)))
            self.blocks.append(f"*SHELL SECTION, ELSET={elset}, MATERIAL={mat}, ORIENTATION={ori}, "
                               f"OFFSET={_fmt(offset)}\n{_fmt(t_m)}")
        self._note_once("PCOMP / MAT8 / ZOFFS shells: one S4/S3 per ply (same GRIDs, OFFSET, ply axes in an "
                        "*ORIENTATION), consecutive equal plies merged; ply materials with nu13 = nu23 = 0 and "
                        "E3 = E2, MAT8 G1Z/G2Z blank -> G12; a soft sandwich core's shear flexibility comes out a "
                        "little low on short wavelengths (impmob_uq.fe.nastran_laminate)")

    def ply_material(self, mid: int, extra_rho: float) -> str:
        """Name of the CalculiX ply material of MAT1/MAT8 ``mid`` with ``extra_rho`` [kg/m^3] added."""
        from . import nastran_laminate as lam

        mat = self.m.materials.get(mid)
        if mat is None:
            raise InputError(f"material {mid}: referenced but not defined")
        base = lam.ply_material(mat, self.us.stress_pa, self.mass_unit / self.L**3)
        if getattr(mat, "ge", 0.0):
            self._note_once(f"{mat.type} GE (structural damping) is not converted; damping is set by the study")
        return self._named_ply(f"PLY{mid}", base.with_density(base.rho + extra_rho))

    def _named_ply(self, prefix: str, ply) -> str:
        """Name of an engineering-constants material (``PREFIX``, ``PREFIX_2``, ...), one per value."""
        for name, known in self.ply_materials.items():
            if known == ply:
                return name
        same = sum(1 for n in self.ply_materials if n.split("_")[0] == prefix)
        name = prefix if same == 0 else f"{prefix}_{same + 1}"
        self.ply_materials[name] = ply
        return name

    def orientation(self, a: np.ndarray, b: np.ndarray) -> str:
        """Name of the ``*ORIENTATION`` (rectangular) with axis 1 along ``a`` and ``b`` in its 1-2 plane."""
        key = tuple(np.round(np.hstack([a, b]), 9) + 0.0)
        if key not in self.orientations:
            self.orientations[key] = f"ORPLY{len(self.orientations) + 1}"
        return self.orientations[key]

    def _unique_elset(self, name: str) -> str:
        base, k = name, 1
        while name in self._elsets:
            k += 1
            name = f"{base}_{k}"
        self._elsets.add(name)
        return name

    def _bar_section(self, prop, eid) -> tuple[str, list[float], float, float, int]:
        """(ccx section, dimensions [m], area [m^2], mass per length [kg/m], mid) of a bar property."""
        L = self.L
        if prop.type in ("PBARL", "PBEAML"):
            dims = [float(d) for d in (prop.dim if prop.type == "PBARL" else prop.dim[0])]
            if prop.type == "PBEAML" and len(prop.dim) > 1 and any(
                    np.any(np.abs(np.asarray(d, float) - dims) > 0) for d in prop.dim[1:]):
                raise BdfCardError(f"PBEAML {prop.pid}: tapered sections are not converted")
            btype = prop.beam_type
            nsm = float(np.atleast_1d(prop.nsm)[0] or 0.0)
            i1, i2 = float(np.atleast_1d(prop.I1())[0]), float(np.atleast_1d(prop.I2())[0])
            area = float(np.atleast_1d(prop.Area())[0])
            if btype == "BAR":
                cands = [("RECT", [dims[0], dims[1]]), ("RECT", [dims[1], dims[0]])]
            elif btype == "ROD":
                cands = [("CIRC", [2 * dims[0], 2 * dims[0]])]  # CalculiX reads CIRC as two diameters
            elif btype == "TUBE":
                cands = [("PIPE", [dims[0], dims[0] - dims[1]])]
            elif btype == "BOX":
                w, h, t1, t2 = dims
                cands = [("BOX", [w, h, t1, t2, t1, t2]), ("BOX", [h, w, t2, t1, t2, t1]),
                         ("BOX", [w, h, t2, t1, t2, t1]), ("BOX", [h, w, t1, t2, t1, t2])]
            else:
                raise BdfCardError(f"{prop.type} {prop.pid}: section {btype!r}; the converter translates BAR, ROD, "
                                   "TUBE and BOX")
            for sec, d in cands:
                ia, ib = _ccx_section_inertia(sec, d)
                if abs(ia - i1) <= 1e-6 * i1 and abs(ib - i2) <= 1e-6 * i2:
                    mid = prop.mid
                    return sec, [x * L for x in d], area * L**2, nsm * self.mass_unit / L, mid
            raise BdfCardError(f"{prop.type} {prop.pid} ({btype} {dims}): no CalculiX {cands[0][0]} orientation "
                               f"reproduces I1 = {i1:.6g}, I2 = {i2:.6g}")
        if prop.type in ("PBAR", "PBEAM"):
            if prop.type == "PBAR":
                area, i1, i2, i12, nsm = prop.A, prop.i1, prop.i2, prop.i12, prop.nsm
            else:
                if len(prop.A) > 1 and (np.ptp(prop.A) > 0 or np.ptp(prop.i1) > 0 or np.ptp(prop.i2) > 0):
                    raise BdfCardError(f"PBEAM {prop.pid}: tapered sections are not converted")
                area, i1, i2, i12, nsm = prop.A[0], prop.i1[0], prop.i2[0], prop.i12[0], prop.nsm[0]
            area, i1, i2, i12, nsm = (float(x or 0.0) for x in (area, i1, i2, i12, nsm))
            if area <= 0 or i1 <= 0 or i2 <= 0:
                raise BdfCardError(f"{prop.type} {prop.pid}: A = {area}, I1 = {i1}, I2 = {i2}; the converter needs a "
                                   "bending section (A, I1, I2 > 0)")
            if abs(i12) > 1e-9 * math.sqrt(i1 * i2):
                raise BdfCardError(f"{prop.type} {prop.pid}: I12 = {i12}; principal axes off the element axes are not "
                                   "converted")
            b = (12.0 * i1 * (i2 / i1) ** 1.5) ** 0.25  # along element z
            a = b * math.sqrt(i1 / i2)  # along element y
            self._note_once(f"{prop.type}: a rectangle with the same I1, I2 (density scaled to the bar's mass per "
                            "length); its axial and torsional stiffness are those of the rectangle (A_rect / A = "
                            f"{a * b / area:.3g} for property {prop.pid})")
            return ("RECT", [a * L, b * L], area * L**2, nsm * self.mass_unit / L, prop.mid)
        raise BdfCardError(f"element {eid}: property {prop.pid} is a {prop.type}; expected PBAR, PBARL, PBEAM or "
                           "PBEAML")

    def bars(self) -> None:
        groups: dict[tuple, list] = defaultdict(list)
        shell_grids = set(self.rot_nodes)  # shells are converted first: only their grids so far
        for eid in sorted(self.m.elements):
            el = self.m.elements[eid]
            if el.type not in ("CBAR", "CBEAM"):
                continue
            if el.type == "CBEAM" and ((el.sa or 0) or (el.sb or 0)):
                raise BdfCardError(f"CBEAM {eid}: warping scalar points SA/SB are not converted")
            ga, gb = int(el.ga), int(el.gb)
            offt = str(getattr(el, "offt", "GGG") or "GGG")
            wa, wb = (np.zeros(3) if w is None else np.asarray(w, float) * self.L for w in (el.wa, el.wb))
            if el.g0 is not None:
                v = self.pos(int(el.g0)) - self.pos(ga)
            else:
                v = np.asarray(el.x, float)
                if offt[0] == "G" and self.cd(ga):
                    v = v @ _local_axes(self.m.coords[self.cd(ga)], self.m.nodes[ga].get_position())
            # offsets in the grid's CD frame (G), basic (B) or element (O) axes; element x from end A to end B
            axes_g = [(_local_axes(self.m.coords[self.cd(g)], self.m.nodes[g].get_position()) if self.cd(g)
                       else np.eye(3)) for g in (ga, gb)]
            wa_b = wa @ axes_g[0] if offt[1] == "G" else wa
            wb_b = wb @ axes_g[1] if offt[2] == "G" else wb
            if "O" in offt[1:]:
                ex0 = self.pos(gb) - self.pos(ga)
                ex0 = ex0 / np.linalg.norm(ex0)
                ey0 = v - (v @ ex0) * ex0
                ey0 = ey0 / np.linalg.norm(ey0)
                elem0 = np.array([ex0, ey0, np.cross(ex0, ey0)])
                wa_b = wa @ elem0 if offt[1] == "O" else wa_b
                wb_b = wb @ elem0 if offt[2] == "O" else wb_b
            xa, xb = self.pos(ga) + wa_b, self.pos(gb) + wb_b
            ex = xb - xa
            length = np.linalg.norm(ex)
            if length <= 0:
                raise InputError(f"{el.type} {eid}: its ends A and B coincide")
            ex = ex / length
            ey = v - (v @ ex) * ex
            if np.linalg.norm(ey) <= 1e-9 * np.linalg.norm(v):
                raise InputError(f"{el.type} {eid}: orientation vector parallel to the bar axis")
            ey = ey / np.linalg.norm(ey)
            axes = np.array([ex, ey, np.cross(ex, ey)])
            na = self._bar_end(el, ga, wa_b, _components(el.pa), axes, "A")
            nb = self._bar_end(el, gb, wb_b, _components(el.pb), axes, "B")
            # a knot at an end (an offset link, or a shell on the same grid): the nu = 0 material in the bar's
            # axes below, so the bar keyed by its axis too
            knot = bool(np.linalg.norm(wa_b) > 0 or np.linalg.norm(wb_b) > 0) or ga in shell_grids or gb in shell_grids
            key = (el.pid, tuple(np.round(ey, 9))) if not knot else (el.pid, tuple(np.round(ey, 9)),
                                                                    tuple(np.round(ex, 9)))
            groups[key].append((el, na, nb, xa, xb, length))
        for key, items in groups.items():
            pid, ey = key[0], key[1]
            prop = self.m.properties[pid]
            sec, dims, area, nsm_l, mid = self._bar_section(prop, items[0][0].eid)
            mat0 = self.m.materials[mid]
            rho = (mat0.rho or 0.0) * self.mass_unit / self.L**3
            a_sec = _ccx_section_area(sec, [d for d in dims])
            mass_per_length = rho * area + nsm_l
            orient = ""
            if len(key) == 3:
                # an offset bar's ends are knots (its link is another beam there), as are the ends on shell grids,
                # where CalculiX's expanded beam with nu > 0 runs 7.5 % stiff in bending (measured on a stiffener:
                # +7.6 %, tests/test_nastran_bdf_links.py); nu = 0 with G = E / (2 (1 + nu)) kept,
                # in the bar's axes (the material is then cubic: off its axes a diagonal bar ran 7 % soft)
                from .nastran_laminate import PlyMaterial

                m1 = self._mat1(mid)
                e = float(m1.e) * self.us.stress_pa
                nu = float(m1.nu) if m1.nu is not None else float(m1.e) / (2 * float(m1.g)) - 1.0
                g = e / (2 * (1 + nu))
                mat = self._named_ply(f"BAR{mid}", PlyMaterial(e, e, e, 0.0, 0.0, 0.0, g, g, g,
                                                              mass_per_length / a_sec))
                orient = f", ORIENTATION={self.orientation(np.array(key[2]), np.array(ey))}"
            else:
                mat = self.material(mid, rho_scale=0.0, extra_mass_per_volume=mass_per_length / a_sec)
            elset = self._unique_elset(f"P{pid}_B32R")
            rows = []
            for el, ga, gb, xa, xb, length in items:
                mid_node = self.aux(0.5 * (xa + xb))
                rows.append([el.eid, ga, mid_node, gb])
                self.struct_eids.append(el.eid)
                self.rot_nodes.update((ga, gb))
                self.structural_mass += mass_per_length * length
            self.elem_counts["B32R"] += len(rows)
            self.blocks.append("\n".join(_lines(f"*ELEMENT, TYPE=B32R, ELSET={elset}", rows)))
            self.blocks.append(f"*BEAM SECTION, ELSET={elset}, MATERIAL={mat}, SECTION={sec}{orient}\n"
                               + ", ".join(_fmt(d) for d in dims) + "\n" + ", ".join(_fmt(c) for c in ey))
        if groups:
            self._note_once("CBAR/CBEAM -> B32R (a mid-node per bar, in NAUX); the section's 1-axis is the bar's "
                            "element y axis (from the orientation vector)")

    def _bar_end(self, el, grid: int, offset_m: np.ndarray, pins: str, axes: np.ndarray, end: str) -> int:
        """The node of a bar end: the grid itself, or a helper node at the offset end tied to the
        grid by a rigid link (a stiff massless B32R: CalculiX's ``*RIGID BODY`` and ``*EQUATION``
        leave beam and shell rotations out, measured), then, with pin flags, a coincident node
        tied by ``*EQUATION`` on the kept translations (element axes); releases must include
        all rotations 4, 5, 6 (CalculiX cannot tie a rotation alone)."""
        node = grid
        if np.linalg.norm(offset_m) > 0:
            node = self.aux(self.pos(grid) + offset_m)
            self._rigid_link(el, grid, node)
        if pins:
            pinned = self.aux(self.pos(node))
            kept = np.array([axes[int(c) - 1] for c in "123" if c not in pins]).reshape(-1, 3)
            for row, col in _rref_rows(kept):
                terms = [(pinned, col + 1, row[col])]
                terms += [(pinned, j + 1, row[j]) for j in range(3) if j != col and abs(row[j]) > 1e-12]
                terms += [(node, j + 1, -row[j]) for j in range(3) if abs(row[j]) > 1e-12]
                self.equations.append(_equation_lines(terms))
            kept_rot = np.array([axes[int(c) - 4] for c in "456" if c not in pins]).reshape(-1, 3)
            if len(kept_rot):
                self._tie_rotations(pinned, node, kept_rot)
            self._note_once("CBAR/CBEAM pin flags: the bar end is a coincident helper node tied by *EQUATION on the "
                            "kept translations (element axes) and, through stiff arms on both nodes, the kept "
                            "rotations")
            node = pinned
        return node

    def _rigid_link(self, el, grid: int, node: int) -> None:
        """A stiff massless B32R from ``grid`` to the offset end ``node`` (a square section of
        twice the side of the bar's area, modulus 1e3 x the bar's, nu = 0, no density)."""
        prop = self.m.properties[el.pid]
        e_link = 1e3 * float(self._mat1(prop.mid).e) * self.us.stress_pa
        side = 2.0 * math.sqrt(max(self._bar_area(prop), 1e-30)) * self.L
        mname = f"LINK_E{e_link:.6g}"
        if mname not in self.materials:
            self.materials[mname] = ((mname, 0.0, 1.0), e_link, 0.0, 0.0)
        xg, xn = self.pos(grid), self.pos(node)
        d = (xn - xg) / np.linalg.norm(xn - xg)
        trial = np.eye(3)[int(np.argmin(np.abs(d)))]
        n1 = trial - (trial @ d) * d
        n1 = n1 / np.linalg.norm(n1)
        mid_node = self.aux(0.5 * (xg + xn))
        e = self.take_eid(None)
        elset = self._unique_elset(f"LINK{e}")
        self.blocks.append(f"*ELEMENT, TYPE=B32R, ELSET={elset}\n{e}, {grid}, {mid_node}, {node}")
        self.blocks.append(f"*BEAM SECTION, ELSET={elset}, MATERIAL={mname}, SECTION=RECT\n{_fmt(side)}, "
                           f"{_fmt(side)}\n" + ", ".join(_fmt(c) for c in n1))
        self.elem_counts["B32R"] += 1
        self.rot_nodes.update((grid, node))
        self._note_once("CBAR/CBEAM offsets WA/WB: the bar runs between the offset ends, each tied to its grid by a "
                        "stiff massless B32R link (modulus 1e3 x the bar's; CalculiX's *RIGID BODY and *EQUATION do "
                        "not tie beam or shell rotations)")

    def _bar_area(self, prop) -> float:
        if prop.type in ("PBARL", "PBEAML"):
            return float(np.atleast_1d(prop.Area())[0])
        return float(np.atleast_1d(prop.A)[0] or 0.0)

    def rods(self) -> None:
        groups: dict[tuple, list] = defaultdict(list)
        for eid in sorted(self.m.elements):
            el = self.m.elements[eid]
            if el.type == "CROD":
                prop = self.m.properties[el.pid]
                groups[("P", el.pid, prop.mid, float(prop.A), float(prop.nsm or 0.0))].append(el)
            elif el.type == "CONROD":
                groups[("C", el.eid, el.mid, float(el.A), float(el.nsm or 0.0))].append(el)
        for (kind, pid, mid, area, nsm), els in groups.items():
            if area <= 0:
                raise InputError(f"{'PROD' if kind == 'P' else 'CONROD'} {pid}: A = {area}; expected > 0")
            a_m2 = area * self.L**2
            nsm_l = nsm * self.mass_unit / self.L
            mat = self.material(mid, extra_mass_per_volume=nsm_l / a_m2)
            rho = self.materials[mat][3]
            elset = self._unique_elset(f"{'P' if kind == 'P' else 'CONROD'}{pid}_T3D2")
            rows = []
            for el in els:
                n1, n2 = (int(n) for n in el.node_ids)
                rows.append([el.eid, n1, n2])
                self.struct_eids.append(el.eid)
                self.structural_mass += rho * a_m2 * np.linalg.norm(self.pos(n2) - self.pos(n1))
            self.elem_counts["T3D2"] += len(rows)
            self.blocks.append("\n".join(_lines(f"*ELEMENT, TYPE=T3D2, ELSET={elset}", rows)))
            self.blocks.append(f"*SOLID SECTION, ELSET={elset}, MATERIAL={mat}\n{_fmt(a_m2)}")
        if groups:
            self._note_once("CROD/CONROD -> T3D2 (axial only: the torsion constant J is not converted)")

    def _spring(self, eid, na, ca, nb, cb, k_si, what) -> None:
        for n in (na, nb):
            if what == "CBUSH" and n:
                # a bush acts along its element axes, whatever the grids' CD: fine unless a *TRANSFORM
                # (a partial SPC in that CD) turns the node's DOFs in CalculiX (checked in constraints)
                self.bush_nodes.add(n)
                continue
            if n and self.cd(n):
                raise BdfCardError(f"{what} {eid}: GRID {n} has a displacement frame CD = {self.cd(n)}; springs on "
                                   "grids with a non-basic CD are not converted")
        if k_si == 0:
            return
        elset = self._unique_elset(f"E{eid}_SPRING" if what != "CBUSH" else f"E{eid}_K{ca}")
        if nb:
            self.blocks.append(f"*ELEMENT, TYPE=SPRING2, ELSET={elset}\n{self.take_eid(eid)}, {na}, {nb}")
            self.blocks.append(f"*SPRING, ELSET={elset}\n{ca}, {cb}\n{_fmt(k_si)}")
            self.elem_counts["SPRING2"] += 1
        else:
            self.blocks.append(f"*ELEMENT, TYPE=SPRING1, ELSET={elset}\n{self.take_eid(eid)}, {na}")
            self.blocks.append(f"*SPRING, ELSET={elset}\n{ca}\n{_fmt(k_si)}")
            self.elem_counts["SPRING1"] += 1

    def take_eid(self, eid: int | None) -> int:
        """``eid`` when not written yet, else a new element id above every id of the deck."""
        if eid is not None and eid not in self.written_eids:
            self.written_eids.add(eid)
            return eid
        e = self.next_eid
        self.next_eid += 1
        self.written_eids.add(e)
        return e

    def springs(self) -> None:
        kf = self.us.force_n / self.L
        for eid in sorted(self.m.elements):
            el = self.m.elements[eid]
            if el.type in ("CELAS1", "CELAS2"):
                k = el.k if el.type == "CELAS2" else self.m.properties[el.pid].k
                k = float(np.atleast_1d(k)[0])
                nodes = [int(n) if n else 0 for n in el.node_ids]
                comps = [int(el.c1 or 0), int(el.c2 or 0)]
                if not nodes[0]:
                    nodes, comps = nodes[::-1], comps[::-1]
                if not nodes[0]:
                    raise InputError(f"{el.type} {eid}: no grid")
                if any(c > 3 for c in comps):
                    if any(0 < c <= 3 for c in comps):
                        raise BdfCardError(f"{el.type} {eid}: components {comps} couple a rotation with a translation; "
                                           "not converted")
                    (na, ca), (nb, cb) = (self._rotation_dof(n, c, el.type, eid) for n, c in zip(nodes, comps))
                    self._spring(eid, na, ca, nb, cb, k * self.us.force_n * self.L, el.type)
                    continue
                self._spring(eid, nodes[0], comps[0], nodes[1], comps[1], k * kf, el.type)
            elif el.type == "CBUSH":
                prop = self.m.properties[el.pid]
                ks = [float(x or 0.0) for x in (list(prop.Ki) + [0.0] * 6)[:6]]
                ga, gb = int(el.Ga()), (int(el.Gb()) if el.Gb() else 0)
                axes = self._bush_axes(el, ga, gb)
                for i in range(6):
                    if ks[i] == 0:
                        continue
                    ax = axes[i % 3]
                    j = int(np.argmax(np.abs(ax)))
                    if abs(abs(ax[j]) - 1.0) > 1e-9:
                        raise BdfCardError(f"CBUSH {eid}: element axis {i % 3 + 1} = {ax.round(6).tolist()} is not a "
                                           "basic axis; only bushes along the basic axes are converted")
                    if i < 3:
                        self._spring(eid, ga, j + 1, gb, j + 1 if gb else 0, ks[i] * kf, "CBUSH")
                    else:
                        na, ca = self._rotation_dof(ga, j + 4, "CBUSH", eid)
                        nb, cb = self._rotation_dof(gb, j + 4, "CBUSH", eid)
                        self._spring(eid, na, ca, nb, cb, ks[i] * self.us.force_n * self.L, "CBUSH")
                if any(ks[:3]):
                    self._note_once("CBUSH: one SPRING per non-zero K1..K3 along the basic axis it acts on "
                                    "(damping B and GE not converted)")

    def _rotation_dof(self, grid: int, comp: int, what: str, eid: int) -> tuple[int, int]:
        """(node, DOF) carrying rotation ``comp`` (4..6) of ``grid``: the ROT NODE of the
        ``*RIGID BODY`` of the grid's RBE2, whose translations 1..3 are the body's rotations
        (a rotational spring there is exact: measured sqrt(k/J) to 7 digits). (0, 0) for ground."""
        if not grid:
            return 0, 0
        if self.cd(grid) and what != "CBUSH":
            raise BdfCardError(f"{what} {eid}: GRID {grid} has a displacement frame CD = {self.cd(grid)}; springs on "
                               "grids with a non-basic CD are not converted")
        rbe = self.rbe2_of_grid.get(grid)
        if (rbe is None or rbe not in self.rigid_sets) and grid in self.rot_nodes:
            return self._rotation_arm(grid, comp)
        if rbe is None or rbe not in self.rigid_sets:
            raise BdfCardError(
                f"{what} {eid}: rotational component {comp} on GRID {grid}, which has no rotation in the model (not "
                "on a shell, beam or RBE2 with CM 123...)")
        if rbe not in self.rbe2_rot:
            self.rbe2_rot[rbe] = self.aux(self.pos(int(self.m.rigid_elements[rbe].gn)))
        self._note_once("rotational CELAS/CBUSH: a SPRING on the rotation node of the grid's RBE2 rigid body "
                        "(its translations are the body's rotations)")
        return self.rbe2_rot[rbe], comp - 3

    def _arm(self, grid: int, a: int) -> tuple[int, int, int, float]:
        """(P+, P-, c, r): a stiff massless B32R arm P- grid P+ along basic axis b = a + 1 (mod 3)
        of half-length r, so that a rotation theta about basic axis a moves its ends by
        +-theta r along c = a x b (CalculiX's springs and MPCs on the rotations of beam and shell
        nodes do not act: this carries a rotation into translations)."""
        key = (grid, a)
        if key in self.arms:
            return self.arms[key]
        b, c = (a + 1) % 3, (a + 2) % 3
        xs = np.array(list(self.nodes_out.values()))
        r = max(0.05 * float(np.linalg.norm(xs.max(axis=0) - xs.min(axis=0))), 1e-3)
        x0 = self.pos(grid)
        p_plus, p_minus = self.aux(x0 + r * np.eye(3)[b]), self.aux(x0 - r * np.eye(3)[b])
        e_link = self.arm_modulus_factor * self._max_modulus()
        mname = f"LINK_E{e_link:.6g}"
        if mname not in self.materials:
            self.materials[mname] = ((mname, 0.0, 1.0), e_link, 0.0, 0.0)
        for end in (p_minus, p_plus):
            e = self.take_eid(None)
            elset = self._unique_elset(f"ARM{e}")
            mid_node = self.aux(0.5 * (x0 + self.pos(end)))
            self.blocks.append(f"*ELEMENT, TYPE=B32R, ELSET={elset}\n{e}, {grid}, {mid_node}, {end}")
            self.blocks.append(f"*BEAM SECTION, ELSET={elset}, MATERIAL={mname}, SECTION=RECT\n{_fmt(r / 2)}, "
                               f"{_fmt(r / 2)}\n" + ", ".join(_fmt(v) for v in np.eye(3)[a]))
            self.elem_counts["B32R"] += 1
        self.rot_nodes.add(grid)
        self.arms[key] = (p_plus, p_minus, c, r)
        return self.arms[key]

    def _rotation_arm(self, grid: int, comp: int) -> tuple[int, int]:
        """(node H, DOF c) whose translation c is the rotation ``comp`` (4..6) of the shell or beam
        node ``grid``: the grid's arm about that axis and ``*EQUATION`` 2 r u_H,c = u_P+,c - u_P-,c,
        H's other DOFs held."""
        key = (grid, comp)
        if key in self.rot_arms:
            return self.rot_arms[key]
        p_plus, p_minus, c, r = self._arm(grid, comp - 4)
        h = self.aux(self.pos(grid))
        self.equations.append(_equation_lines([(h, c + 1, 2 * r), (p_plus, c + 1, -1.0), (p_minus, c + 1, 1.0)]))
        self.extra_boundary += [f"{h}, {d}, {d}" for d in (1, 2, 3) if d != c + 1]
        self.rot_arms[key] = (h, c + 1)
        self._note_once("rotational CELAS/CBUSH on a shell or beam grid: a stiff massless B32R arm through the grid "
                        "turns its rotation into the relative motion of the arm's ends, which an *EQUATION gives to a "
                        "helper node carrying the spring")
        return h, c + 1

    def _tie_rotations(self, dep: int, ind: int, rows: np.ndarray) -> None:
        """``*EQUATION`` rows . (theta_dep - theta_ind) = 0 (rows (k, 3) in basic components),
        through the two nodes' arms; a dependent arm end per row."""
        for row, col in _rref_rows(rows):
            terms = []
            for a in [col] + [j for j in range(3) if j != col]:
                if abs(row[a]) <= 1e-12:
                    continue
                pd, md, c, _ = self._arm(dep, a)
                pi, mi, c2, _ = self._arm(ind, a)
                terms += [(pd, c + 1, row[a]), (md, c + 1, -row[a]), (pi, c2 + 1, -row[a]), (mi, c2 + 1, row[a])]
            self.equations.append(_equation_lines(terms))

    def _max_modulus(self) -> float:
        """Largest modulus of the deck's MAT1/MAT8 [Pa]."""
        vals = [float(getattr(m, "e", None) or getattr(m, "e11", None) or 0.0) for m in self.m.materials.values()]
        return max(vals + [1.0]) * self.us.stress_pa

    def _bush_axes(self, el, ga, gb) -> np.ndarray:
        cid = el.cid
        if cid is not None and cid >= 0:
            c = self.m.coords[cid]
            if c.Type != "R":
                raise BdfCardError(f"CBUSH {el.eid}: CID {cid} is not rectangular")
            return np.asarray(c.beta(), float)
        if gb:
            ex = self.pos(gb) - self.pos(ga)
            if np.linalg.norm(ex) > 0:
                ex = ex / np.linalg.norm(ex)
                v = (self.pos(int(el.g0)) - self.pos(ga)) if el.g0 else np.asarray(el.x, float)
                ey = v - (v @ ex) * ex
                ey = ey / np.linalg.norm(ey)
                return np.array([ex, ey, np.cross(ex, ey)])
        raise BdfCardError(f"CBUSH {el.eid}: coincident or grounded grids need CID >= 0 (element axes)")

    # ----------------------------------------------------------------- rigid elements
    def rbe(self) -> None:
        for eid in sorted(self.m.rigid_elements):
            r = self.m.rigid_elements[eid]
            if r.type == "RBE2":
                cm = _components(r.cm)
                deps = [int(n) for n in r.Gmi]
                gn = int(r.gn)
                if set("123") <= set(cm):
                    self.rigid_sets[eid] = list(deps)
                    self.rbe2_of_grid.setdefault(gn, eid)
                    for d in deps:
                        self.rbe2_of_grid.setdefault(d, eid)
                    if cm != "123456":
                        self._note_once("RBE2 with CM 123 (without all rotations): converted as CM 123456, a "
                                        "*RIGID BODY; it ties the dependent grids' translations (their own rotations "
                                        "are never tied by CalculiX's rigid bodies, whatever CM says)")
                else:
                    x0 = self.pos(gn)
                    for d in deps:
                        if np.linalg.norm(self.pos(d) - x0) > 1e-9 * max(1.0, np.linalg.norm(x0)) or \
                                set(cm) - set("123"):
                            raise BdfCardError(f"RBE2 {eid}: CM = {cm} on non-coincident grids (or rotations only); "
                                               "the converter needs CM with 1, 2, 3 or coincident grids")
                        for c in cm:
                            self.equations.append(_equation_lines([(d, int(c), 1.0), (gn, int(c), -1.0)]))
            elif r.type == "RBE3":
                self._rbe3(eid, r)
            else:
                raise BdfCardError(f"{r.type} {eid}: not converted")

    def _rbe3(self, eid, r) -> None:
        ref = int(r.refgrid)
        refc = _components(r.refc)
        um = [(int(g), int(ch)) for g, c in zip(r.Gmi or [], r.Cmi or []) for ch in _components(c)]
        if um and (set(refc) - set("123") or any(c > 3 for _, c in um)):
            raise BdfCardError(f"RBE3 {eid}: UM components {um} with REFC = {refc}; the converter takes UM with "
                               "translations only and REFC within 123")
        x0 = self.pos(ref)
        rows = []  # (node, comp, weight)
        for wt, comp, nodes in zip(r.weights, r.comps, r.Gijs):
            comp = _components(comp)
            if set(comp) - set("123"):
                raise BdfCardError(f"RBE3 {eid}: rotational dependent components {comp} are not converted")
            for n in nodes:
                if self.cd(int(n)):
                    raise BdfCardError(f"RBE3 {eid}: GRID {n} has CD = {self.cd(int(n))}; not converted")
                for c in comp:
                    rows.append((int(n), int(c), float(wt)))
        # Nastran's RBE3: reference motion q (6) = weighted least-squares rigid fit of the dependent translations
        g = np.zeros((len(rows), 6))
        w = np.zeros(len(rows))
        for k, (n, c, wt) in enumerate(rows):
            gi = np.hstack([np.eye(3), -_skew(self.pos(n) - x0)])
            g[k] = gi[c - 1]
            w[k] = wt
        a = g.T @ (w[:, None] * g)
        needed = sorted({int(c) for c in refc})
        if set(refc) - set("123") and ref in self.rot_nodes:
            raise BdfCardError(f"RBE3 {eid}: REFC {refc} on GRID {ref}, which has rotations in CalculiX (a shell or "
                               "beam grid): not converted")
        # the rigid motions the dependent translations do not see (collinear or too few grids): the null
        # space of a, judged with the rotations scaled by the grids' size so that the test has no units
        arm = max(float(np.max(np.linalg.norm(np.array([self.pos(n) for n, _, _ in rows]) - x0, axis=1))), 1e-300)
        sc = np.array([1.0] * 3 + [arm] * 3)
        lam, vec = np.linalg.eigh(a / np.outer(sc, sc))
        null = vec[:, lam <= 1e-9 * max(float(lam.max()), 1e-300)]
        if null.size:
            blind = [c for c in needed if np.linalg.norm(null[c - 1]) > 1e-6]
            if blind:
                names = "".join(map(str, blind))
                raise InputError(f"RBE3 {eid}: its weighted grids {sorted({n for n, _, _ in rows})} (collinear or too "
                                 f"few) do not define the reference GRID {ref}'s components {names} (REFC {refc}): "
                                 f"{null.shape[1]} rigid motion(s) move none of their weighted components; expected "
                                 "non-collinear grids, or a reference on their line with REFC within 123")
            fit = np.linalg.pinv(a) @ (g.T * w[None, :])  # the determined components are unique
        else:
            fit = np.linalg.solve(a, g.T * w[None, :])  # (6, n_rows): q = fit @ u
        self.rbe3_of_ref[ref] = eid
        self.rbe3_fit[eid] = (ref, x0, rows, fit)
        self._pattern_springs(ref)  # the reference is then a node of an element (an interface point)
        if um:
            self._rbe3_um(eid, ref, needed, um, rows, fit)
            return
        for c in needed:
            if c > 3:
                continue
            self._fit_equation(ref, c, np.eye(6)[c - 1], rows, fit)
        if set(refc) - set("123"):
            self._note_once("RBE3 REFC rotations: the reference grid has no rotations in CalculiX; a CONM2 on it gets "
                            "its rotations from the same rigid fit")

    def _rbe3_um(self, eid, ref, needed, um, rows, fit) -> None:
        """The RBE3 equations solved for the UM components instead of the reference's (the same
        constraints, other eliminated DOFs: the reference may then be held or loaded)."""
        dofs = [(ref, c) for c in needed] + [(n, c) for n, c, _ in rows]
        index = {}
        for k, d in enumerate(dofs):
            index.setdefault(d, k)
        eqs = np.zeros((len(needed), len(dofs)))
        for i, c in enumerate(needed):
            eqs[i, index[(ref, c)]] += 1.0
            for k, ((n, cc, _), a) in enumerate(zip(rows, np.eye(6)[c - 1] @ fit)):
                eqs[i, index[(n, cc)]] -= a
        if len(um) != len(needed) or any(d not in index for d in um):
            raise InputError(f"RBE3 {eid}: UM components {um}; expected {len(needed)} components (as many as REFC "
                             f"{''.join(map(str, needed))}) of its dependent grids")
        cols = [index[d] for d in um]
        try:
            solved = np.linalg.solve(eqs[:, cols], eqs)
        except np.linalg.LinAlgError:
            raise InputError(f"RBE3 {eid}: the UM components {um} cannot replace the reference's (singular)") from None
        big = np.max(np.abs(solved))
        for i, (g, c) in enumerate(um):
            terms = [(g, c, 1.0)]
            for k, d in enumerate(dofs):
                if k != cols[i] and abs(solved[i, k]) > 1e-12 * big and index[d] == k:
                    terms.append((d[0], d[1], float(solved[i, k])))
            self.equations.append(_equation_lines(terms))
        self._note_once("RBE3 with UM: its equations are solved for the UM components (the reference is then "
                        "independent)")

    def _fit_equation(self, node, comp, row6, rows, fit) -> None:
        coef = row6 @ fit
        big = np.max(np.abs(coef)) if coef.size else 0.0
        terms = [(node, comp, 1.0)]
        for (n, c, _), a in zip(rows, coef):
            if abs(a) > 1e-12 * big:
                terms.append((n, c, -float(a)))
        self.equations.append(_equation_lines(terms))

    # ----------------------------------------------------------------- masses
    def masses(self, keep: bool = True) -> None:
        for eid in sorted(self.m.masses):
            cm = self.m.masses[eid]
            if cm.type != "CONM2":
                raise BdfCardError(f"{cm.type} {eid}: not converted (CONM2 only)")
            grid = int(cm.nid)
            m_si = float(cm.mass) * self.mass_unit
            x_grid = self.pos(grid)
            X = np.asarray(cm.X, float)
            inertia = np.asarray(cm.Inertia(), float)
            cid = int(cm.cid)
            if cid == -1:
                cg = X * self.L
                rot = np.eye(3)
            else:
                beta = _local_axes(self.m.coords[cid], self.m.nodes[grid].get_position()) if cid else np.eye(3)
                rot = beta.T  # columns: frame axes in basic
                cg = x_grid + rot @ X * self.L
            inertia_si = rot @ inertia @ rot.T * self.mass_unit * self.L**2
            self.conm2_out.append((eid, grid, m_si, cg, inertia_si))
            if not keep:
                continue
            if m_si <= 0:
                if np.any(inertia_si != 0):
                    raise InputError(f"CONM2 {eid}: inertia without mass; expected a mass > 0")
                continue
            offset = cg - x_grid
            pts = _cluster(m_si, inertia_si)
            if len(pts) == 1 and np.linalg.norm(offset) <= 1e-12 * max(1.0, np.linalg.norm(x_grid)):
                self._mass_element(eid, grid, m_si)
                continue
            if grid in self.rbe2_of_grid:
                rbe = self.rbe2_of_grid[grid]
                for dx, mk in pts:
                    n = self.aux(cg + dx)
                    self._mass_element(None, n, mk)
                    self.rigid_sets[rbe].append(n)
            elif grid in self.rbe3_of_ref:
                _ref, x0, rows, fit = self.rbe3_fit[self.rbe3_of_ref[grid]]
                for dx, mk in pts:
                    n = self.aux(cg + dx)
                    self._mass_element(None, n, mk)
                    self._pattern_springs(n)
                    gi = np.hstack([np.eye(3), -_skew(cg + dx - x0)])
                    for c in (1, 2, 3):
                        self._fit_equation(n, c, gi[c - 1], rows, fit)
            elif grid in self.rot_nodes:
                for dx, mk in pts:
                    n = self.aux(cg + dx)
                    self._mass_element(None, n, mk)
                    self._pattern_springs(n)
                    self._conm2_body(grid).append(n)
            else:
                raise BdfCardError(
                    f"CONM2 {eid}: offset {np.round(offset, 9).tolist()} m / inertia on GRID {grid}, which has no "
                    "rotations in the model (not on a shell or beam) and is neither an RBE2 grid nor an RBE3 "
                    "reference; CalculiX point masses carry no rotations: attach the mass to an RBE2 or RBE3, or take "
                    "the CONM2 as a unit ([carrier] conm2 = \"units\")")
        for grid, members in self.conm2_bodies.items():
            rot = self.aux(self.pos(grid))
            ref = self.aux(self.pos(grid))
            self.blocks.append("\n".join([f"*NSET, NSET=CONM2_BODY_{grid}"] +
                                         [", ".join(str(n) for n in members[k:k + 8])
                                          for k in range(0, len(members), 8)]))
            self.blocks.append(f"*RIGID BODY, NSET=CONM2_BODY_{grid}, REF NODE={ref}, ROT NODE={rot}")
        if self.conm2_bodies:
            self._note_once("CONM2 with offset or inertia on a shell or beam grid (no RBE2/RBE3): two stiff massless "
                            "B32R arms through the grid (its elements' knot carries the grid's rotations into the "
                            "arms' ends) and a *RIGID BODY over the four arm ends and the point masses")
        if self.conm2_out and not keep:
            self._note_once(f"CONM2 x{len(self.conm2_out)} left out (conm2='skip'): their grids are in the node sets "
                            "CONM2_<eid>, their masses in BdfConversion.conm2 (units to attach there)")
        elif self.conm2_out:
            self._note_once("CONM2 with offset or inertia: six point masses (same mass, CG and inertia tensor) tied "
                            "to the grid's RBE2 rigid body or RBE3 fit")

    def _conm2_body(self, grid: int) -> list[int]:
        """Members of the rigid body that carries the CONM2 masses of the shell or beam node ``grid``
        (no RBE2/RBE3 there): the ends of the grid's arms about basic x and y (along y and z; four
        non-collinear points, so the body's three rotations are those of the grid, through the knot
        of the arms with the grid's elements; CalculiX's ``*RIGID BODY`` ties translations only), the
        point masses appended by the caller. One body per grid (a node is in one rigid body)."""
        if grid not in self.conm2_bodies:
            ends = []
            for a in (0, 1):
                p_plus, p_minus, _, _ = self._arm(grid, a)
                ends += [p_plus, p_minus]
            self.conm2_bodies[grid] = ends
        return self.conm2_bodies[grid]

    def _pattern_springs(self, node) -> None:
        """Zero-stiffness SPRING1 on x, y, z of a mass node whose DOFs are ``*EQUATION``-dependent:
        CalculiX builds the matrix pattern from stiffness elements, and without them the mass of
        an MPC-dependent node falls outside it (``*ERROR in add_sm_ei: coefficient should be 0``).
        Every RBE3 reference gets them too, so that it is a node of an element (an interface point
        for the deck carrier builder)."""
        if node in self.pattern_nodes:
            return
        self.pattern_nodes.add(node)
        for c in (1, 2, 3):
            elset = self._unique_elset(f"ZERO{node}_{c}")
            self.blocks.append(f"*ELEMENT, TYPE=SPRING1, ELSET={elset}\n{self.take_eid(None)}, {node}\n"
                               f"*SPRING, ELSET={elset}\n{c}\n0.")

    def _mass_element(self, eid, node, m_si) -> None:
        if node in self.laminate_nodes:
            # a MASS on a grid of stacked ply shells (a CalculiX knot) fails without them
            # (``*ERROR in add_bo_st: coefficient should be 0``, measured)
            self._pattern_springs(node)
        e = self.take_eid(eid)
        elset = self._unique_elset(f"MASS{e}")
        self.blocks.append(f"*ELEMENT, TYPE=MASS, ELSET={elset}\n{e}, {node}\n*MASS, ELSET={elset}\n{_fmt(m_si)}")
        self.elem_counts["MASS"] += 1

    # ----------------------------------------------------------------- constraints
    def constraints(self) -> dict:
        ids = set()
        cc = self.m.case_control_deck
        if cc is not None:
            for sc in cc.subcases.values():
                if "SPC" in sc:
                    ids.add(int(sc.get_parameter("SPC")[0]))
        held: dict[int, set] = defaultdict(set)
        if len(ids) > 1:
            raise InputError(f"case control: subcases select different SPC sets {sorted(ids)}; expected one "
                             "(the carrier's boundary)")
        if ids:
            sid = ids.pop()
            with quiet():
                try:
                    spcs = self.m.get_SPCx_node_ids_c1(sid)
                except Exception as exc:  # noqa: BLE001 - pyNastran raises plain errors for a missing set
                    raise InputError(f"case control SPC = {sid}: {exc}") from None
            for nid, comps in spcs.items():
                held[int(nid)].update(_components(comps))
            for card in self.m.spcs.get(sid, []):
                if card.type == "SPC" and any(float(v or 0.0) != 0.0 for v in card.enforced):
                    self._note_once(f"SPC {sid}: non-zero enforced values are held at zero (modal analysis)")
        elif self.m.spcs:
            self._note_once(f"SPC sets {sorted(self.m.spcs)} are not selected by the case control: not applied "
                            "(as in Nastran)")
        for nid, node in self.m.nodes.items():
            if _components(node.ps):
                held[int(nid)].update(_components(node.ps))
        lines = []
        transforms = []
        for nid in sorted(held):
            comps = "".join(sorted(held[nid]))
            cd = self.cd(nid)
            trans = [c for c in comps if c in "123"]
            rots = [c for c in comps if c in "456"]
            if cd and 0 < len(trans) < 3:
                if nid in self.bush_nodes:
                    raise BdfCardError(f"GRID {nid}: a CBUSH and a partial SPC {trans} in its CD frame {cd} (a "
                                       "*TRANSFORM turns the node's DOFs, the bush's springs act on basic ones); not "
                                       "converted")
                ax = _local_axes(self.m.coords[cd], self.m.nodes[nid].get_position())
                transforms.append(f"*NSET, NSET=TR{nid}\n{nid}\n*TRANSFORM, NSET=TR{nid}, TYPE=R\n"
                                  + ", ".join(_fmt(v) for v in np.hstack([ax[0], ax[1]])))
            if cd and 0 < len(rots) < 3:
                raise BdfCardError(f"SPC on GRID {nid}: rotations {rots} in CD frame {cd}; partial rotations in a "
                                   "non-basic frame are not converted")
            for c in trans:
                lines.append(f"{nid}, {c}, {c}")
            if rots:
                if nid in self.rot_nodes:
                    for c in rots:
                        lines.append(f"{nid}, {c}, {c}")
                elif nid in self.rbe2_ref_rot:
                    rn = self.rbe2_ref_rot[nid]
                    for c in rots:
                        lines.append(f"{rn}, {int(c) - 3}, {int(c) - 3}")
        self.blocks.extend(transforms)
        lines += self.extra_boundary
        if lines:
            self.blocks.append("\n".join(["*BOUNDARY"] + lines))
        return {n: "".join(sorted(v)) for n, v in held.items()}

    def rigid_bodies(self) -> None:
        for eid, members in self.rigid_sets.items():
            r = self.m.rigid_elements[eid]
            gn = int(r.gn)
            rot = self.rbe2_rot[eid] if eid in self.rbe2_rot else self.aux(self.pos(gn))
            self.rbe2_ref_rot.setdefault(gn, rot)
            self.blocks.append("\n".join([f"*NSET, NSET=RBE2_{eid}"] +
                                         [", ".join(str(n) for n in members[k:k + 8])
                                          for k in range(0, len(members), 8)]))
            self.blocks.append(f"*RIGID BODY, NSET=RBE2_{eid}, REF NODE={gn}, ROT NODE={rot}")

    # ----------------------------------------------------------------- assemble
    def deck(self, skipped: Mapping) -> str:
        head = [
            f"** CalculiX model converted from the Nastran deck {self.source} by impmob_uq.fe.nastran_bdf",
            f"** deck units {self.us.name} (PARAM,WTMASS = {self.wtmass:g}) -> SI: m, N, kg, s",
            "** model data only (no *STEP); GRID ids = node ids, element ids kept; helper nodes in NAUX",
        ]
        out = head + ["*NODE, NSET=NGRID"]
        out += [f"{n}, {_fmt(x[0])}, {_fmt(x[1])}, {_fmt(x[2])}" for n, x in sorted(self.nodes_out.items())]
        body_blocks = list(self.blocks)
        if self.aux_nodes:
            out.append("*NODE, NSET=NAUX")
            out += [f"{n}, {_fmt(x[0])}, {_fmt(x[1])}, {_fmt(x[2])}" for n, x in sorted(self.aux_nodes.items())]
        for eid, grid, *_ in self.conm2_out:
            out.append(f"*NSET, NSET=CONM2_{eid}\n{grid}")
        for name, (key, e, nu, rho) in self.materials.items():
            out.append(f"*MATERIAL, NAME={name}\n*ELASTIC\n{_fmt(e)}, {_fmt(nu)}\n*DENSITY\n{_fmt(rho)}")
        for name, ply in self.ply_materials.items():
            out.append(f"*MATERIAL, NAME={name}\n{ply.elastic_lines(_fmt)}\n*DENSITY\n{_fmt(ply.rho)}")
        for key, name in self.orientations.items():
            out.append(f"*ORIENTATION, NAME={name}, SYSTEM=RECTANGULAR\n" + ", ".join(_fmt(v) for v in key))
        out += body_blocks
        if self.struct_eids:
            ids = sorted(self.struct_eids)
            out.append("*ELSET, ELSET=ESTRUCT")
            out += [", ".join(str(e) for e in ids[k:k + 12]) for k in range(0, len(ids), 12)]
        for eq in self.equations:
            out.append("*EQUATION")
            out += eq
        return "\n".join(out) + "\n"


def _ccx_section_inertia(sec: str, d) -> tuple[float, float]:
    """(I about the section's 2-axis, I about its 1-axis) of a CalculiX section: bending with
    deflection along the 1-axis (Nastran I1 when the 1-axis is element y) and along the 2-axis."""
    if sec == "RECT":
        a, b = d
        return b * a**3 / 12.0, a * b**3 / 12.0
    if sec == "CIRC":  # two diameters (measured: radii give half the frequency)
        r1, r2 = d[0] / 2, d[1] / 2
        return math.pi * r2 * r1**3 / 4.0, math.pi * r1 * r2**3 / 4.0
    if sec == "PIPE":
        ro, t = d
        i = math.pi * (ro**4 - (ro - t) ** 4) / 4.0
        return i, i
    if sec == "BOX":
        a, b, t1, t2, t3, t4 = d  # a along 1, b along 2; t1, t3 walls normal to 1; t2, t4 walls normal to 2
        ai, bi = a - t1 - t3, b - t2 - t4
        return (b * a**3 - bi * ai**3) / 12.0, (a * b**3 - ai * bi**3) / 12.0
    raise ValueError(sec)


def _ccx_section_area(sec: str, d) -> float:
    if sec == "RECT":
        return d[0] * d[1]
    if sec == "CIRC":
        return math.pi * d[0] * d[1] / 4.0
    if sec == "PIPE":
        ro, t = d
        return math.pi * (ro**2 - (ro - t) ** 2)
    if sec == "BOX":
        a, b, t1, t2, t3, t4 = d
        return a * b - (a - t1 - t3) * (b - t2 - t4)
    raise ValueError(sec)


def read_bdf(bdf_path: str | os.PathLike):
    """The pyNastran ``BDF`` of the deck (cross-referenced); :class:`InputError` when unreadable."""
    path = Path(bdf_path)
    if not path.is_file():
        raise InputError(f"bdf_path: {str(path)!r} does not exist; expected a Nastran bulk data file")
    bdf = pynastran("bdf.bdf")
    with quiet():
        try:
            model = bdf.read_bdf(str(path), xref=True, debug=None, validate=True)
        except Exception as exc:  # noqa: BLE001 - pyNastran raises many plain exception types on bad decks
            raise InputError(f"bdf_path: pyNastran could not read {str(path)!r}: {type(exc).__name__}: {exc}") from None
    return model


CONM2_MODES = ("mass", "skip")


def convert_bdf(bdf_path: str | os.PathLike, out_dir: str | os.PathLike, *, units: str,
                conm2: str = "mass") -> BdfConversion:
    """Convert a Nastran deck to a CalculiX model deck in SI (see the module docstring).

    Parameters
    ----------
    bdf_path : path
        The Nastran deck (executive and case control optional; the case control's SPC selects
        the boundary).
    out_dir : path
        Folder for ``<deck stem>.inp`` (created).
    units : str
        The deck's unit system, one of :data:`UNIT_SYSTEMS` (e.g. ``"in-lbf-s"``,
        ``"mm-N-t"``); PARAM,WTMASS is applied on top.
    conm2 : {"mass", "skip"}
        ``"mass"``: the CONM2s are converted (masses of the model). ``"skip"``: they are left
        out of the CalculiX deck (the carrier without its boxes, which become equipment units
        at their grids); they are still listed in :attr:`BdfConversion.conm2` and their grids
        in the node sets ``CONM2_<eid>``.

    Returns
    -------
    BdfConversion

    Raises
    ------
    BdfCardError
        Structural cards that are not converted (all of them, with their counts, in one
        message) or a card whose options are not converted.
    InputError
        Unreadable deck, unknown units, inconsistent data.
    """
    us = unit_system(units)
    if conm2 not in CONM2_MODES:
        raise InputError(f"conm2: {conm2!r}; expected one of {CONM2_MODES}")
    path = Path(bdf_path)
    model = read_bdf(path)
    conv = _Converter(model, us, path.name)
    skipped = conv.scan_cards()
    conv.grids()
    conv.shells()
    conv.bars()
    conv.rods()
    conv.rbe()
    conv.masses(keep=conm2 == "mass")
    conv.springs()
    conv.rigid_bodies()
    constrained = conv.constraints()
    text = conv.deck(skipped)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    inp = out / f"{path.stem}.inp"
    inp.write_text(text)
    grid_ids = tuple(sorted(conv.nodes_out))
    conm2_mass = sum(c[2] for c in conv.conm2_out) if conm2 == "mass" else 0.0
    if conv.wtmass != 1.0:
        conv.notes.append(f"PARAM,WTMASS = {conv.wtmass:g} applied to every mass term")
    return BdfConversion(
        inp_path=inp,
        units=us.name,
        wtmass=conv.wtmass,
        skipped=dict(skipped),
        notes=list(conv.notes),
        conm2=list(conv.conm2_out),
        mass_kg=float(conv.structural_mass + conm2_mass),
        structural_mass_kg=float(conv.structural_mass),
        grid_ids=grid_ids,
        grid_positions_m=np.array([conv.nodes_out[n] for n in grid_ids]).reshape(-1, 3),
        constrained=constrained,
        element_counts=dict(conv.elem_counts),
        first_aux_node=conv.first_aux,
        cards=dict(model.card_count),
    )
