"""Carrier modal data from the analyst's own CalculiX deck (issue #14).

The user's ``.inp`` (with its ``*INCLUDE`` files) holds the model definition only: nodes,
elements, materials, sections and the ``*BOUNDARY`` that ties the carrier to the primary
structure (fixed base). :func:`build_deck_carrier` reads the deck (:func:`read_deck`), finds the
interface points (by node number, node set or coordinates), appends the steps it needs and runs
``ccx`` once:

* ``*FREQUENCY, STORAGE=YES`` with ``nev, 0, max_frequency_hz``: CalculiX's eigenvectors are
  mass-normalized (Eq. 8); the run is repeated with more eigenpairs until at least one computed
  eigenpair lies above the top frequency (so no mode of the band is missing);
* one ``*STATIC`` step per interface DOF with a unit load (``*CLOAD, OP=NEW``, so loads do not
  accumulate): the static compliance G of Eq. (20) column by column.

It reads the frequencies, the shapes at the interface DOFs, CalculiX's participation factors
``L_nr = phi_n^T M r_r`` (same sign convention as its eigenvectors: positive when the mode moves
with the base direction) and effective masses for every base direction, and G. The rigid-body
shapes of the interface DOFs are the motion per unit base motion about ``base_reference_m``.

The carrier's rigid-body mass comes from the same run: ``*EL PRINT`` ``EMAS`` (mass, centre of
gravity and second moments of the elements) plus the ``*MASS`` elements read from the deck;
CalculiX's ``TOTAL EFFECTIVE MASS`` is not used, it is wrong on expanded elements with
constraints (3.37 kg on the 1.56 kg test beam held axially at every node; 8.9 kg in-plane on a
26.8 kg panel held in-plane everywhere). One static step per translational base direction with
a unit gravity load (``*DLOAD GRAV``) tells whether the base can excite the carrier in it.

Checks (in :class:`DeckCarrierReport`): at least one eigenpair above the top frequency; the
shapes are mass-normalized (CalculiX's effective mass ``L^2 / (phi^T M phi)`` equals ``L^2``);
per base direction, the effective masses of the kept modes are at most the carrier's mass (the
rest, reported as the residual fraction, is in the truncated modes and on the held DOFs); the
base moves the carrier in every direction asked (else "zero mass in a base direction"); G is
symmetric and positive definite.

Participation factors. CalculiX 2.20's ``*FREQUENCY`` table is wrong on elements it runs as
C3D8I (S4 shells, B31 beams, C3D8I solids: 8.7x the mass of a B31 cantilever, 3x the
participation of an S4 strip, measured), and off by up to 20 % on the higher modes of the S8R
panel: its modal sum ``sum phi L / omega^2`` moves away from the static gravity solve
``K^-1 M r`` as modes are added (0.99980 with modes to 3 kHz, 0.99973 to 6 kHz). By default the
translational factors therefore come from one modal ``*STEADY STATE DYNAMICS`` step per
direction with a unit gravity load at 1 mHz, ``L_n = q_n (omega_n^2 (1 + j eta) - omega^2)``
from CalculiX's modal factors ``q_n``: its modal sum converges to the static solve (1.000089,
1.000017) and it is within 0.3 % of Euler-Bernoulli on the B31 cantilever and the S4 strip.
Rotational directions use the table (refused on C3D8I decks). GRAV skips ``*MASS`` elements in that step, so
their load is a ``*CLOAD``; on a DOF that a ``*RIGID BODY`` or an ``*EQUATION`` makes dependent
such a load is wrong in CalculiX's modal dynamics on shell decks (a CONM2 on an RBE2 or RBE3 of
a converted Nastran deck: 0.82 .. 1.19 x the static solve), so it is moved to the independent
DOFs it depends on first (:func:`_mass_loads`; exact, as in statics). The modes' reaction forces
(``RF`` of the ``*FREQUENCY`` step, the route of :mod:`impmob_uq.fe.nastran_op2` with Nastran's
SPC forces) are no alternative here: CalculiX prints ``K phi`` (no inertia term), which misses
the consistent-mass coupling of the free DOFs to the held ones (1 % low on the S4 plate).

What CalculiX outputs at a node: translations only. Shells and beams are expanded to solids
internally and neither the ``.dat`` nor the ``.frd`` holds nodal rotations (checked on B31/B32
beam nodes with ccx 2.20: ``*NODE PRINT`` ``U`` prints vx, vy, vz). Rotations exist at the
reference node of a ``*RIGID BODY`` that names a ``ROT NODE``: the rotation node's three
translations are the rigid body's rotations about x, y, z, and a moment is a force on it. An
interface point with rotational DOFs must therefore be such a reference node (an RBE2-like
spider over the mounting nodes); anything else is refused with the recipe.

Units: the deck is taken to be in SI (m, kg, s, N); a deck in other units must be converted
first (the Nastran converter writes SI).
"""

from __future__ import annotations

import hashlib
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np

from ..errors import FEError, InputError
from ..model import DAMPING_MODELS, Carrier
from .attachments import CONNECTION_STIFFNESS
from .calculix import ccx_version, parse_dat, run_ccx

__all__ = ["DOFS", "InterfacePoint", "DeckModel", "DeckCarrierReport", "read_deck", "resolve_interface",
           "deck_files_digest", "build_deck_carrier"]

#: interface DOF names (labels "<point>.<dof>") and their CalculiX DOF numbers
DOFS = ("x", "y", "z", "rx", "ry", "rz")
_TRANSLATIONS = ("x", "y", "z")
#: base directions a carrier built here can have
DIRECTIONS = DOFS
_AXIS = {"x": 0, "y": 1, "z": 2, "rx": 0, "ry": 1, "rz": 2}
#: element types CalculiX expands to solids (shell or beam nodes)
_SHELL_PREFIXES = ("S3", "S4", "S6", "S8", "M3D")
_BEAM_PREFIXES = ("B31", "B32")
_ONE_D = ("SPRING", "DASHPOT", "MASS", "GAP", "D")
#: nodes per element of the common CalculiX types (element lines continue until they are all read)
_NODES_PER_ELEMENT = {
    **{t: 4 for t in ("C3D4", "S4", "S4R", "M3D4", "M3D4R", "CPS4", "CPE4", "CAX4", "CPS4R", "CPE4R", "CAX4R")},
    **{t: 8 for t in ("C3D8", "C3D8R", "C3D8I", "S8", "S8R", "M3D8", "M3D8R", "CPS8", "CPE8", "CAX8", "CPS8R",
                      "CPE8R", "CAX8R")},
    **{t: 3 for t in ("S3", "M3D3", "CPS3", "CPE3", "CAX3", "B32", "B32R", "T3D3")},
    **{t: 6 for t in ("C3D6", "S6", "M3D6", "CPS6", "CPE6", "CAX6")},
    **{t: 2 for t in ("B31", "B31R", "T3D2", "SPRING2", "DASHPOTA", "DASHPOT2", "GAPUNI")},
    **{t: 1 for t in ("SPRING1", "DASHPOT1", "MASS")},
    "C3D10": 10, "C3D10T": 10, "C3D15": 15, "C3D20": 20, "C3D20R": 20,
}
#: names the bridge gives its own sets and elements (must not clash with the user's)
_PREFIX = "IMPMOB_"
#: bumped when what the builder computes changes (part of the carrier-cache key)
BUILDER_VERSION = 3
#: how the translational participation factors are obtained (part of the carrier-cache key): a
#: modal steady-state step under unit gravity, the *MASS loads moved to independent DOFs
PARTICIPATION_ROUTE = "steady-state unit gravity; *MASS loads on independent DOFs"
#: ARPACK eigenpairs asked first (more while all lie inside the band)
NEV_START = 20
NEV_MAX = 4000


# --------------------------------------------------------------------------- interface points
@dataclass(frozen=True)
class InterfacePoint:
    """Where a unit attaches: one node of the deck and the DOFs used there.

    Give exactly one of ``node`` (node number), ``node_set`` (a ``*NSET`` holding one node) or
    ``position_m`` (the nearest node within ``tolerance_m`` is taken).

    Parameters
    ----------
    name : str
        Point name; the carrier's DOF labels are ``"<name>.<dof>"``.
    node : int, optional
    node_set : str, optional
    position_m : (3,) [m], optional
    dofs : sequence of {"x", "y", "z", "rx", "ry", "rz"}
        Rotations need a ``*RIGID BODY`` reference node with a ``ROT NODE`` (module docstring).
    tolerance_m : float [m]
        Largest distance from ``position_m`` to the node taken.
    """

    name: str
    node: int | None = None
    node_set: str | None = None
    position_m: Sequence[float] | None = None
    dofs: Sequence[str] = ("z",)
    tolerance_m: float = 1e-3

    def __post_init__(self):
        s = object.__setattr__
        if not isinstance(self.name, str) or not self.name.strip():
            raise InputError(f"interface point name: {self.name!r}; expected a non-empty string")
        given = [k for k in ("node", "node_set", "position_m") if getattr(self, k) is not None]
        if len(given) != 1:
            raise InputError(f"interface point {self.name!r}: {given or 'none'} given; expected exactly one of "
                             "node, node_set, position_m")
        if self.node is not None:
            if isinstance(self.node, bool) or not isinstance(self.node, (int, np.integer)) or self.node <= 0:
                raise InputError(f"interface point {self.name!r}.node: {self.node!r}; expected a node number > 0")
            s(self, "node", int(self.node))
        if self.node_set is not None and (not isinstance(self.node_set, str) or not self.node_set.strip()):
            raise InputError(f"interface point {self.name!r}.node_set: {self.node_set!r}; expected a set name")
        if self.position_m is not None:
            try:
                pos = tuple(float(v) for v in self.position_m)
            except (TypeError, ValueError):
                pos = ()
            if len(pos) != 3 or not all(math.isfinite(v) for v in pos):
                raise InputError(f"interface point {self.name!r}.position_m: {self.position_m!r}; expected "
                                 "[x, y, z] in m")
            s(self, "position_m", pos)
        dofs = (self.dofs,) if isinstance(self.dofs, str) else tuple(self.dofs)
        bad = [d for d in dofs if d not in DOFS]
        if not dofs or bad or len(set(dofs)) != len(dofs):
            raise InputError(f"interface point {self.name!r}.dofs: {list(dofs)!r}; expected distinct DOFs among "
                             f"{list(DOFS)}")
        s(self, "dofs", dofs)
        tol = self.tolerance_m
        if isinstance(tol, bool) or not isinstance(tol, (int, float)) or not math.isfinite(tol) or tol <= 0:
            raise InputError(f"interface point {self.name!r}.tolerance_m: {tol!r}; expected a distance > 0 m")
        s(self, "tolerance_m", float(tol))

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(f"{self.name}.{d}" for d in self.dofs)

    def spec(self) -> dict:
        """Plain description (cache key, metadata)."""
        return {"name": self.name, "node": self.node, "node_set": self.node_set,
                "position_m": None if self.position_m is None else list(self.position_m),
                "dofs": list(self.dofs), "tolerance_m": self.tolerance_m}


# --------------------------------------------------------------------------- deck reading
@dataclass
class DeckModel:
    """What the bridge needs to know of a user deck.

    Attributes
    ----------
    path : Path
        The main deck.
    files : list of Path
        The deck and every ``*INCLUDE`` (in reading order).
    text : str
        The flattened deck (includes inlined), run by ccx.
    nodes : dict ``{id: (x, y, z)}`` [m]
    element_nodes : dict ``{element id: (type, node ids)}``
    node_sets, element_sets : dict ``{NAME (upper case): [ids]}``
    rigid_bodies : list of dict ``{"nset", "ref", "rot"}``
    transformed_sets : list of str  node sets with a ``*TRANSFORM``
    structural_damping : list of float  ``*DAMPING, STRUCTURAL`` values of the materials
    n_materials : int
    point_masses : list of (node, mass_kg)  the ``*MASS`` elements
    equations : list of list of (node, dof, coefficient)  the ``*EQUATION`` constraints (the first
        term's DOF is the dependent one, as CalculiX takes it)
    """

    path: Path
    files: list
    text: str
    nodes: dict
    element_nodes: dict
    node_sets: dict
    element_sets: dict
    rigid_bodies: list
    transformed_sets: list
    structural_damping: list
    n_materials: int = 0
    point_masses: list = field(default_factory=list)
    equations: list = field(default_factory=list)
    _types_of_node: dict | None = field(default=None, repr=False)

    @property
    def element_types(self) -> dict:
        out: dict[str, int] = {}
        for typ, _ in self.element_nodes.values():
            out[typ] = out.get(typ, 0) + 1
        return out

    def types_of_node(self, node: int) -> set:
        if self._types_of_node is None:
            tab: dict[int, set] = {}
            for typ, ns in self.element_nodes.values():
                for n in ns:
                    tab.setdefault(n, set()).add(typ)
            self._types_of_node = tab
        return self._types_of_node.get(node, set())

    def rigid_body_of_ref(self, node: int) -> dict | None:
        for rb in self.rigid_bodies:
            if rb["ref"] == node:
                return rb
        return None


def _params(line: str) -> tuple[str, dict]:
    parts = [p.strip() for p in line[1:].split(",")]
    kw = re.sub(r"\s+", " ", parts[0].upper())
    params = {}
    for p in parts[1:]:
        if not p:
            continue
        if "=" in p:
            k, v = p.split("=", 1)
            params[re.sub(r"\s+", " ", k.strip().upper())] = v.strip()
        else:
            params[re.sub(r"\s+", " ", p.upper())] = ""
    return kw, params


def _read_lines(path: Path, seen: list, depth: int = 0) -> list[tuple[str, Path, int]]:
    """Lines of ``path`` with its includes inlined: ``(text, file, line number)``."""
    if depth > 20:
        raise InputError(f"deck {str(path)!r}: *INCLUDE nested more than 20 deep (a cycle?)")
    try:
        raw = path.read_text(errors="replace")
    except OSError as exc:
        raise InputError(f"deck file {str(path)!r}: cannot be read ({exc})") from None
    seen.append(path)
    out = []
    for i, ln in enumerate(raw.splitlines(), 1):
        s = ln.strip()
        if s.startswith("*") and not s.startswith("**") and re.match(r"^\*\s*INCLUDE\b", s, flags=re.I):
            _, prm = _params(s)
            name = prm.get("INPUT", "").strip().strip('"')
            if not name:
                raise InputError(f"deck {path.name!r} line {i}: *INCLUDE without INPUT=<file>")
            inc = Path(name).expanduser()
            if not inc.is_absolute():
                inc = (path.parent / inc).resolve()
            if not inc.is_file():
                raise InputError(f"deck {path.name!r} line {i}: *INCLUDE file {name!r} not found (resolved to "
                                 f"{str(inc)!r})")
            out += _read_lines(inc, seen, depth + 1)
        else:
            out.append((ln, path, i))
    return out


def _ints(fields: list[str]) -> list[int]:
    return [int(float(f)) for f in fields if f]


def read_deck(deck_path) -> DeckModel:
    """Read a CalculiX deck (model definition, ``*INCLUDE`` files inlined).

    Raises
    ------
    InputError
        Missing file or include, a ``*STEP`` in the deck (the bridge appends its own steps), a
        card it cannot read (node, element or set lines).
    """
    path = Path(deck_path).expanduser()
    if not path.is_file():
        raise InputError(f"deck {str(path)!r}: not found; expected a CalculiX .inp file")
    path = path.resolve()
    files: list[Path] = []
    lines = _read_lines(path, files)
    nodes: dict[int, tuple] = {}
    elements: dict[int, tuple] = {}
    nsets: dict[str, list] = {}
    elsets: dict[str, list] = {}
    rigid, transformed, damping = [], [], []
    mass_cards: dict[str, float] = {}
    equations: list[list] = []
    eq_terms: list | None = None  # terms of the *EQUATION being read, eq_n: their count
    eq_n = 0
    n_mat = 0
    kw, prm = None, {}
    pending: list[str] = []  # continued element line
    for text, src, no in lines:
        s = text.strip()
        if not s or s.startswith("**"):
            continue
        where = f"deck {src.name!r} line {no}"
        if s.startswith("*"):
            kw, prm = _params(s)
            pending = []
            if eq_terms is not None:
                raise InputError(f"{where}: *EQUATION with {eq_n} terms ends after {len(eq_terms)}; expected {eq_n} "
                                 "(node, dof, coefficient) terms")
            if kw == "STEP":
                raise InputError(f"{where}: *STEP found; expected the model definition only (nodes, elements, "
                                 "materials, sections, *BOUNDARY): the bridge appends its own steps")
            if kw == "RIGID BODY":
                ref = prm.get("REF NODE")
                rot = prm.get("ROT NODE")
                rigid.append({"nset": prm.get("NSET", "").upper(), "elset": prm.get("ELSET", "").upper(),
                              "ref": int(ref) if ref and ref.isdigit() else None,
                              "rot": int(rot) if rot and rot.isdigit() else None})
            elif kw == "TRANSFORM":
                transformed.append(prm.get("NSET", "").upper())
            elif kw == "DAMPING" and "STRUCTURAL" in prm:
                try:
                    damping.append(float(prm["STRUCTURAL"]))
                except ValueError:
                    raise InputError(f"{where}: *DAMPING, STRUCTURAL={prm['STRUCTURAL']!r}; expected a number") \
                        from None
            elif kw == "MATERIAL":
                n_mat += 1
            continue
        fields = [f.strip() for f in s.split(",")]
        try:
            if kw == "NODE":
                k = int(fields[0])
                xyz = [float(v) for v in fields[1:4] if v] + [0.0] * 3
                nodes[k] = tuple(xyz[:3])
                if prm.get("NSET"):
                    nsets.setdefault(prm["NSET"].upper(), []).append(k)
            elif kw == "ELEMENT":
                typ = prm.get("TYPE", "").upper()
                allf = pending + [f for f in fields if f]
                count = _NODES_PER_ELEMENT.get(typ)
                if (count is not None and len(allf) < count + 1) or (count is None and s.endswith(",")):
                    pending = allf
                    continue
                pending = []
                ids = _ints(allf)
                elements[ids[0]] = (typ, tuple(ids[1:]))
                if prm.get("ELSET"):
                    elsets.setdefault(prm["ELSET"].upper(), []).append(ids[0])
            elif kw == "EQUATION":
                if eq_terms is None:
                    eq_n, eq_terms = int(fields[0]), []
                    if eq_n < 1:
                        raise ValueError(fields[0])
                else:
                    vals = [f for f in fields if f]
                    if len(vals) % 3:
                        raise ValueError(s)
                    eq_terms += [(int(vals[k]), int(vals[k + 1]), float(vals[k + 2])) for k in range(0, len(vals), 3)]
                    if len(eq_terms) >= eq_n:
                        if len(eq_terms) > eq_n:
                            raise ValueError(s)
                        equations.append(eq_terms)
                        eq_terms = None
            elif kw == "MASS" and "ELSET" in prm:
                mass_cards[prm["ELSET"].upper()] = float(fields[0])
                kw = None  # one data line
            elif kw in ("NSET", "ELSET"):
                name = prm.get(kw, "").upper()
                target = nsets if kw == "NSET" else elsets
                lst = target.setdefault(name, [])
                if "GENERATE" in prm:
                    a, b, *c = _ints(fields)
                    lst += list(range(a, b + 1, c[0] if c else 1))
                else:
                    for f in fields:
                        if not f:
                            continue
                        if re.match(r"^[-+]?\d+$", f):
                            lst.append(int(f))
                        else:
                            lst += target.get(f.upper(), [])
        except (ValueError, IndexError):
            raise InputError(f"{where}: {s!r} does not read as a *{kw} data line") from None
    if eq_terms is not None:
        raise InputError(f"deck {path.name!r}: the last *EQUATION has {len(eq_terms)} of its {eq_n} terms; expected "
                         f"{eq_n} (node, dof, coefficient) terms")
    if not nodes:
        raise InputError(f"deck {path.name!r}: no *NODE found; expected a model definition")
    if not elements:
        raise InputError(f"deck {path.name!r}: no *ELEMENT found; expected a model definition")
    text = "\n".join(t for t, _, _ in lines) + "\n"
    point = []
    for name, m in mass_cards.items():
        for e in elsets.get(name, []):
            typ, ns = elements.get(e, ("", ()))
            if typ == "MASS" and ns:
                point.append((ns[0], m))
    return DeckModel(path, files, text, nodes, elements, nsets, elsets, rigid, transformed, damping, n_mat, point,
                     equations)


def deck_files_digest(deck: DeckModel | str | Path) -> list[tuple[str, str]]:
    """``[(file name relative to the deck's folder, sha256 of its bytes)]`` of the deck and its includes."""
    model = deck if isinstance(deck, DeckModel) else read_deck(deck)
    out = []
    for p in model.files:
        try:
            rel = str(p.relative_to(model.path.parent))
        except ValueError:
            rel = str(p)
        out.append((rel, hashlib.sha256(p.read_bytes()).hexdigest()))
    return out


# --------------------------------------------------------------------------- interface nodes
@dataclass(frozen=True)
class _Resolved:
    point: InterfacePoint
    node: int
    rot_node: int | None
    distance_m: float


def _candidates(model: DeckModel) -> np.ndarray:
    used = set()
    for _, ns in model.element_nodes.values():
        used.update(ns)
    used |= {rb["ref"] for rb in model.rigid_bodies if rb["ref"] is not None}
    used -= {rb["rot"] for rb in model.rigid_bodies if rb["rot"] is not None}
    return np.array(sorted(k for k in used if k in model.nodes), dtype=int)


def resolve_interface(model: DeckModel, interface: Sequence[InterfacePoint]) -> list[_Resolved]:
    """The node (and rotation node) of every interface point; :class:`InputError` naming the
    point when a node, node set or position does not lead to one usable node."""
    if not interface:
        raise InputError("interface: empty; expected one or more interface points")
    names = [p.name for p in interface]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise InputError(f"interface: point names {dup} used twice; expected unique names")
    cand = None
    out = []
    for p in interface:
        dist = 0.0
        if p.node is not None:
            node = p.node
            if node not in model.nodes:
                raise InputError(f"interface point {p.name!r}.node: {node} is not a node of the deck "
                                 f"{model.path.name!r}")
        elif p.node_set is not None:
            members = sorted(set(model.node_sets.get(p.node_set.upper(), [])))
            if p.node_set.upper() not in model.node_sets:
                raise InputError(f"interface point {p.name!r}.node_set: {p.node_set!r} is not a *NSET of the deck "
                                 f"{model.path.name!r} (sets: {sorted(model.node_sets)[:12]})")
            if len(members) != 1:
                raise InputError(f"interface point {p.name!r}.node_set: {p.node_set!r} holds {len(members)} nodes; "
                                 "expected one node (tie several with *RIGID BODY and name its REF NODE)")
            node = members[0]
        else:
            if cand is None:
                cand = _candidates(model)
                cand_xyz = np.array([model.nodes[k] for k in cand])
            d = np.linalg.norm(cand_xyz - np.asarray(p.position_m), axis=1)
            order = np.argsort(d, kind="stable")
            i = int(order[0])
            dist = float(d[i])
            if dist > p.tolerance_m:
                raise InputError(
                    f"interface point {p.name!r}.position_m: {list(p.position_m)} m is off the mesh: the closest "
                    f"node is {int(cand[i])} at {list(model.nodes[int(cand[i])])} m, {dist:.6g} m away; expected "
                    f"a node within tolerance_m = {p.tolerance_m:g} m")
            ties = [int(cand[j]) for j in order if d[j] <= dist + 1e-12]
            refs = [k for k in ties if model.rigid_body_of_ref(k) is not None]
            node = refs[0] if refs else ties[0]
        rot = None
        rots = [d for d in p.dofs if d not in _TRANSLATIONS]
        rb = model.rigid_body_of_ref(node)
        if rots:
            if rb is None or rb["rot"] is None:
                what = sorted(model.types_of_node(node)) or ["no element"]
                raise InputError(
                    f"interface point {p.name!r}.dofs: rotations {rots} at node {node} ({'/'.join(what)}): CalculiX "
                    "outputs translations only at element nodes (shells and beams are expanded to solids; neither "
                    "the .dat nor the .frd holds nodal rotations). Tie the node to its neighbours with "
                    f"'*RIGID BODY, NSET=<nodes>, REF NODE={node}, ROT NODE=<a new node>' and use that reference "
                    "node, or use translations only")
            rot = rb["rot"]
            if rot not in model.nodes:
                raise InputError(f"interface point {p.name!r}: ROT NODE {rot} of the rigid body at node {node} "
                                 "has no *NODE line")
        if not model.types_of_node(node) and rb is None:
            raise InputError(f"interface point {p.name!r}: node {node} belongs to no element and is no rigid-body "
                             "reference node; expected a node of the structure")
        for t in model.transformed_sets:
            if node in model.node_sets.get(t, []):
                raise InputError(f"interface point {p.name!r}: node {node} has a *TRANSFORM (set {t!r}); expected "
                                 "a node in the global frame (its DOFs are labelled x, y, z)")
        out.append(_Resolved(p, node, rot, dist))
    nodes = [r.node for r in out]
    if len(set(nodes)) != len(nodes):
        pairs = {r.point.name: r.node for r in out}
        raise InputError(f"interface: two points share a node ({pairs}); expected distinct nodes")
    return out


# --------------------------------------------------------------------------- report
@dataclass(frozen=True)
class DeckCarrierReport:
    """What the bridge did and checked.

    Attributes
    ----------
    deck : str
        The deck's path.
    files : list of (name, sha256)
    nodes : dict ``{point: node}``;  rot_nodes : dict ``{point: ROT NODE}`` (rotational points)
    distances_m : dict ``{point: distance of the node from position_m}`` [m]
    n_modes : int  modes at or below the top frequency;  nev : int  eigenpairs computed
    max_frequency_hz, top_mode_hz : float [Hz]
    rigid_mass_kg : dict ``{direction: rigid-body mass}`` [kg]; rotations: inertia [kg m^2] about the
        axis through ``base_reference_m`` (``*MASS`` elements as points, their rotary inertia left out)
    kept_fraction, residual_fraction : dict ``{direction: fraction of the rigid-body mass}`` in the kept
        modes, and in the truncated modes and on the held DOFs
    mass_kg : float  the carrier's mass (elements' ``EMAS`` plus the ``*MASS`` elements)
    centre_of_gravity_m : (3,) [m]
    normalization_error : float  max |L^2 - m_eff| / max m_eff (0: mass-normalized shapes)
    compliance_asymmetry : float  max |G - G^T| / max |G| before symmetrizing
    compliance_eigenvalues : (min, max) of G
    gravity_modal_ratio : dict ``{direction: sum_n phi_n L_n / omega_n^2 over the kept modes, divided by
        the static response to a unit gravity (K^-1 M r)}`` at the interface DOF that moves most (-> 1
        from below or above as modes are added: the participation factors agree with the static solve)
    element_types : dict  ``{type: count}``
    notes : list of str
    cpu_s, wall_s : float [s];  ccx_version : str
    """

    deck: str
    files: list
    nodes: dict
    rot_nodes: dict
    distances_m: dict
    n_modes: int
    nev: int
    max_frequency_hz: float
    top_mode_hz: float
    rigid_mass_kg: dict
    kept_fraction: dict
    residual_fraction: dict
    mass_kg: float
    centre_of_gravity_m: tuple
    normalization_error: float
    compliance_asymmetry: float
    compliance_eigenvalues: tuple
    gravity_modal_ratio: dict
    element_types: dict
    notes: list
    cpu_s: float
    wall_s: float
    ccx_version: str

    def lines(self) -> list[str]:
        """The checks, one line each (printed by ``impmob-uq carrier build``)."""
        out = [f"deck {self.deck} ({len(self.files)} file(s); elements "
               + ", ".join(f"{k} x{v}" for k, v in sorted(self.element_types.items())) + ")",
               f"modes: {self.n_modes} to {self.max_frequency_hz:g} Hz (highest kept {self.top_mode_hz:.6g} Hz; "
               f"{self.nev} eigenpairs computed, so the band is complete)",
               f"mass normalization: max |L^2 - m_eff| / m_eff = {self.normalization_error:.2e}"]
        cg = ", ".join(f"{v:.4g}" for v in self.centre_of_gravity_m)
        out.append(f"mass {self.mass_kg:.6g} kg, centre of gravity ({cg}) m")
        for d, m in self.rigid_mass_kg.items():
            out.append(f"direction {d}: rigid-body {'mass' if d in _TRANSLATIONS else 'inertia'} {m:.6g} "
                       f"{'kg' if d in _TRANSLATIONS else 'kg m^2'}; effective mass of the kept modes "
                       f"{100 * self.kept_fraction[d]:.2f} %, residual (truncated modes and held DOFs) "
                       f"{100 * self.residual_fraction[d]:.2f} %")
        for d, r in self.gravity_modal_ratio.items():
            out.append(f"direction {d}: kept modes give {r:.6f} x the static response to unit gravity at the interface")
        lo, hi = self.compliance_eigenvalues
        out.append(f"static compliance G: {len(self.nodes)} point(s), symmetric to {self.compliance_asymmetry:.1e}, "
                   f"eigenvalues {lo:.4g} .. {hi:.4g} (positive definite)")
        out += [f"note: {n}" for n in self.notes]
        out.append(f"ccx {self.ccx_version}: {self.wall_s:.1f} s wall, {self.cpu_s:.1f} s CPU")
        return out

    def as_metadata(self) -> dict:
        return {"deck": self.deck, "files": [list(f) for f in self.files], "interface_nodes": dict(self.nodes),
                "rotation_nodes": dict(self.rot_nodes), "node_distance_m": dict(self.distances_m),
                "n_modes": self.n_modes, "nev": self.nev, "max_frequency_hz": self.max_frequency_hz,
                "top_mode_hz": self.top_mode_hz, "rigid_mass_kg": dict(self.rigid_mass_kg),
                "kept_mass_fraction": dict(self.kept_fraction), "residual_mass_fraction": dict(self.residual_fraction),
                "mass_kg": self.mass_kg, "centre_of_gravity_m": list(self.centre_of_gravity_m),
                "normalization_error": self.normalization_error,
                "compliance_asymmetry": self.compliance_asymmetry,
                "compliance_eigenvalues": list(self.compliance_eigenvalues),
                "gravity_modal_ratio": dict(self.gravity_modal_ratio), "element_types": dict(self.element_types),
                "notes": list(self.notes), "ccx_version": self.ccx_version,
                "cpu_s": self.cpu_s, "wall_s": self.wall_s}


# --------------------------------------------------------------------------- builder
def _dof_rows(resolved: list[_Resolved]) -> list[tuple[str, int, int]]:
    """``(label, node to load/read, component 0..2)`` per interface DOF."""
    rows = []
    for r in resolved:
        for d in r.point.dofs:
            node = r.node if d in _TRANSLATIONS else r.rot_node
            rows.append((f"{r.point.name}.{d}", node, _AXIS[d]))
    return rows


def _connection_lines(model: DeckModel, resolved: list[_Resolved]) -> tuple[list[str], list[str]]:
    """SPRING1 of negligible stiffness on interface nodes of shells and beams without a 1-D
    element (CalculiX ties a node with a 1-D element into the expanded element differently; the
    coupled run attaches the units by 1-D elements, so the carrier run has one too)."""
    first = max(model.element_nodes) + 1
    lines, notes, k = [], [], 0
    for r in resolved:
        types = model.types_of_node(r.node)
        expanded = any(t.startswith(_SHELL_PREFIXES + _BEAM_PREFIXES) for t in types)
        has_1d = any(t.startswith(_ONE_D) for t in types)
        if not expanded or has_1d:
            continue
        comp = next((_AXIS[d] for d in r.point.dofs if d in _TRANSLATIONS), 2) + 1
        lines += [f"*ELEMENT, TYPE=SPRING1, ELSET={_PREFIX}ECONN{k}", f"{first + k}, {r.node}",
                  f"*SPRING, ELSET={_PREFIX}ECONN{k}", f"{comp}", f"{CONNECTION_STIFFNESS:.9g}"]
        k += 1
    if k:
        notes.append(f"{k} interface node(s) of shells/beams got a connection SPRING1 of {CONNECTION_STIFFNESS:g} N/m "
                     "(the same node tie-in as a coupled run with the units attached)")
    return lines, notes


def _id_lines(ids) -> list[str]:
    ids = list(ids)
    return [", ".join(str(n) for n in ids[i:i + 12]) + "," for i in range(0, len(ids), 12)]


def _incompatible(model: DeckModel) -> list[str]:
    """Element types CalculiX 2.20 expands to (or runs as) C3D8I: its *FREQUENCY participation factors
    on them are wrong (the incompatible modes enter r^T M phi: 8.7x the mass of a B31 cantilever,
    3x the participation of an S4 strip, measured), so they come from a steady-state step."""
    return sorted(t for t in model.element_types if t in ("S4", "B31", "C3D8I", "M3D4"))


#: excitation frequency of the steady-state steps that give the participation factors [Hz]
SSD_FREQUENCY_HZ = 1e-3


def _eigen_table(dat_text: str) -> tuple[np.ndarray, np.ndarray]:
    """Mode numbers and frequencies [Hz] of the first ``EIGENVALUE OUTPUT`` table. The numbers need
    not start at 1: eigenpairs below the band's lower bound (0 Hz) are computed but not listed."""
    lines = dat_text.splitlines()
    for i, ln in enumerate(lines):
        if "E I G E N V A L U E   O U T P U T" in ln:
            nums, fs, j = [], [], i + 1
            while j < len(lines) and not re.match(r"^\s*\d+\s+[-+]?\d", lines[j]):
                j += 1
            while j < len(lines):
                parts = lines[j].split()
                if len(parts) != 5 or not parts[0].isdigit():
                    break
                nums.append(int(parts[0]))
                fs.append(float(parts[3].replace("D", "E")))
                j += 1
            return np.array(nums, dtype=int), np.array(fs)
    return np.zeros(0, dtype=int), np.zeros(0)


def _ssd_factors(dat_text: str) -> list[np.ndarray]:
    """Rows (mode, f, Re q, Im q) of every ``PARTICIPATION FACTORS FOR FREQUENCY`` table."""
    lines = dat_text.splitlines()
    out = []
    for i, ln in enumerate(lines):
        if re.search(r"P A R T I C I P A T I O N\s+F A C T O R S\s+F O R\s+F R E Q U E N C Y", ln):
            rows, j = [], i + 1
            while j < len(lines) and not re.match(r"^\s*\d+\s+[-+]?\d", lines[j]):
                j += 1
            while j < len(lines):
                parts = lines[j].split()
                if len(parts) != 4 or not parts[0].isdigit():
                    break
                rows.append([float(v.replace("D", "E")) for v in parts])
                j += 1
            out.append(np.array(rows).reshape(-1, 4))
    return out


def _mpc_dependents(model: DeckModel) -> tuple[dict, dict]:
    """``({(node, dof): equation terms}, {node: rigid body})``: the DOFs a ``*EQUATION`` makes
    dependent (its first term) and the nodes a ``*RIGID BODY`` makes dependent (its set but the
    reference and rotation nodes)."""
    eqs = {}
    for terms in model.equations:
        eqs.setdefault((terms[0][0], terms[0][1]), terms)
    bodies = {}
    for rb in model.rigid_bodies:
        members = set(model.node_sets.get(rb["nset"], [])) if rb["nset"] else set()
        for e in model.element_sets.get(rb["elset"], []) if rb.get("elset") else []:
            members.update(model.element_nodes.get(e, ("", ()))[1])
        for k in members - {rb["ref"], rb["rot"]}:
            bodies.setdefault(k, rb)
    return eqs, bodies


def _mass_loads(model: DeckModel, axis: int) -> list[tuple[int, int, float]]:
    """Nodal loads ``(node, dof 1..6 as CalculiX numbers them, value)`` of a unit gravity along
    ``axis`` on the ``*MASS`` elements, on independent DOFs only.

    A ``*CLOAD`` on a DOF that a ``*RIGID BODY`` or an ``*EQUATION`` makes dependent is wrong in
    CalculiX 2.20's modal steady-state dynamics (measured on the 0.6 x 0.4 m clamped S4 plate of
    tests/test_conm2_units.py, 60 modes: masses on the dependent nodes of a rigid body give a
    modal sum ``sum phi L / omega^2`` of 0.91 .. 1.05 x the static gravity solve, a mass on an
    RBE3 reference 0.82 .. 1.19; with the loads moved, 0.99986 .. 1.000000; the static step takes
    the same loads right). So every such load is moved to the DOFs it depends on, as the
    constraint does in statics: along an equation ``sum c_i u_i = 0`` a load F on the dependent
    DOF puts ``-F c_i / c_0`` on DOF i; on a rigid body's dependent node at x, F on the reference
    node and ``(x - x_ref) x F`` on the rotation node (its translations are the body's
    rotations). Chains are followed to independent DOFs.
    """
    eqs, bodies = _mpc_dependents(model)
    transformed = {k for t in model.transformed_sets for k in model.node_sets.get(t, [])}
    out: dict[tuple[int, int], float] = {}

    def put(node: int, dof: int, val: float, depth: int, origin: int):
        if depth > 100:
            raise InputError(f"deck {model.path.name!r}: the *EQUATION / *RIGID BODY constraints of the *MASS node "
                             f"{origin} do not lead to independent DOFs (a cycle?); expected acyclic constraints")
        if node in transformed:
            raise InputError(f"deck {model.path.name!r}: node {node} (load path of the *MASS node {origin}) has a "
                             "*TRANSFORM; expected *MASS elements and their constraints in the global frame")
        if (node, dof) in eqs:
            terms = eqs[(node, dof)]
            c0 = terms[0][2]
            for n2, d2, c in terms[1:]:
                put(n2, d2, -val * c / c0, depth + 1, origin)
            return
        rb = bodies.get(node) if dof <= 3 else None
        if rb is not None:
            if rb["ref"] is None or rb["rot"] is None:
                raise InputError(f"deck {model.path.name!r}: the *MASS node {origin} hangs on a *RIGID BODY (set "
                                 f"{rb['nset'] or rb['elset']!r}) without REF NODE and ROT NODE; expected both given")
            arm = np.asarray(model.nodes[node], dtype=float) - np.asarray(model.nodes[rb["ref"]], dtype=float)
            force = np.zeros(3)
            force[dof - 1] = val
            put(rb["ref"], dof, val, depth + 1, origin)
            for b, mom in enumerate(np.cross(arm, force)):
                if mom != 0.0:
                    put(rb["rot"], b + 1, float(mom), depth + 1, origin)
            return
        out[(node, dof)] = out.get((node, dof), 0.0) + val

    for node, m in model.point_masses:
        put(node, axis + 1, float(m), 0, node)
    return [(n, d, v) for (n, d), v in sorted(out.items()) if v != 0.0]


def _run_deck(model: DeckModel, rows, conn_lines, max_frequency_hz: float, nev: int, gravity_dirs,
              ssd_dirs=()) -> str:
    """The user's model, then the bridge's sets and steps: modes, one unit load per interface DOF
    (the first also prints the elements' mass EMAS), one unit gravity load per direction."""
    nif = sorted({n for _, n, _ in rows})
    body = [e for e, (t, _) in sorted(model.element_nodes.items()) if not t.startswith(("SPRING", "DASHPOT", "GAP"))]
    solid = [e for e in body if model.element_nodes[e][0] != "MASS"]
    lines = [model.text.rstrip("\n"), "** ---- impmob_uq.fe.user_deck: interface nodes and analysis steps"]
    lines += conn_lines
    lines += [f"*NSET, NSET={_PREFIX}NIF"] + _id_lines(nif)
    lines += [f"*ELSET, ELSET={_PREFIX}EBODY"] + _id_lines(body)
    if solid:
        lines += [f"*ELSET, ELSET={_PREFIX}EMASS"] + _id_lines(solid)
    lines += ["*STEP", "*FREQUENCY, STORAGE=YES", f"{int(nev)}, 0., {float(max_frequency_hz):.9g}",
              f"*NODE PRINT, NSET={_PREFIX}NIF", "U", "*END STEP"]
    for k, (label, node, comp) in enumerate(rows):
        lines += ["*STEP", "*STATIC", f"** unit load on {label}", "*CLOAD, OP=NEW", f"{node}, {comp + 1}, 1.",
                  f"*NODE PRINT, NSET={_PREFIX}NIF", "U"]
        if k == 0 and solid:
            lines += [f"*EL PRINT, ELSET={_PREFIX}EMASS, TOTALS=ONLY", "EMAS"]
        lines.append("*END STEP")
    last = rows[-1][1]
    for d in gravity_dirs:
        e = [0.0, 0.0, 0.0]
        e[_AXIS[d]] = 1.0
        lines += ["*STEP", "*STATIC", f"** unit gravity along {d}", "*CLOAD, OP=NEW", f"{last}, 1, 0.",
                  "*DLOAD, OP=NEW", f"{_PREFIX}EBODY, GRAV, 1., {e[0]:g}, {e[1]:g}, {e[2]:g}",
                  f"*NODE PRINT, NSET={_PREFIX}NIF", "U", "*END STEP"]
    # last: the modal load phi^T M r of a unit gravity along d, from the stored eigenmodes (GRAV
    # skips MASS elements in steady-state dynamics: their load is a *CLOAD, moved off DOFs that
    # constraints make dependent, see _mass_loads); the loads of the steps before are replaced (OP=NEW)
    for d in ssd_dirs:
        e = [0.0, 0.0, 0.0]
        e[_AXIS[d]] = 1.0
        f0 = SSD_FREQUENCY_HZ
        lines += ["*STEP", "*STEADY STATE DYNAMICS", f"{f0:g}, {2 * f0:g}, 2, 1.", "*DLOAD, OP=NEW",
                  f"{_PREFIX}EBODY, GRAV, 1., {e[0]:g}, {e[1]:g}, {e[2]:g}", "*CLOAD, OP=NEW", f"{last}, 1, 0."]
        lines += [f"{node}, {dof}, {v:.12g}" for node, dof, v in _mass_loads(model, _AXIS[d])]
        lines.append("*END STEP")
    return "\n".join(lines) + "\n"


_RE_EMAS = {
    "mass": re.compile(r"total mass for set"),
    "cg": re.compile(r"center of gravity for set"),
    "second": re.compile(r"total mass moment of inertia \(xx"),
}


def _read_emas(dat_text: str) -> tuple[float, np.ndarray, np.ndarray] | None:
    """(mass [kg], centre of gravity (3,) [m], second moments int x_i x_j dm (3, 3) [kg m^2] about the
    origin) from the ``EMAS`` totals; CalculiX labels the second moments "mass moment of inertia"."""
    lines = dat_text.splitlines()
    got = {}
    for i, ln in enumerate(lines):
        for key, rx in _RE_EMAS.items():
            if key not in got and rx.search(ln) and "about the center" not in ln:
                j = i + 1
                while j < len(lines) and not lines[j].strip():
                    j += 1
                try:
                    got[key] = [float(v.replace("D", "E")) for v in lines[j].split()]
                except (ValueError, IndexError):
                    raise FEError(f".dat parse error: no numbers after {ln.strip()!r}") from None
    if set(got) != set(_RE_EMAS):
        return None
    xx, yy, zz, xy, xz, yz = got["second"][:6]
    s2 = np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])
    return float(got["mass"][0]), np.array(got["cg"][:3]), s2


def _rigid_body_mass(model: DeckModel, emas, ref) -> tuple[float, np.ndarray, np.ndarray]:
    """Total mass, centre of gravity and the second-moment tensor about ``ref`` of the model."""
    m, cg, s2 = emas if emas is not None else (0.0, np.zeros(3), np.zeros((3, 3)))
    first = m * cg
    for node, mp in model.point_masses:
        x = np.asarray(model.nodes[node], dtype=float)
        m += mp
        first = first + mp * x
        s2 = s2 + mp * np.outer(x, x)
    if not m > 0:
        raise FEError(f"deck {model.path.name!r}: the model has no mass (no element density, no *MASS)")
    cg = first / m
    # about ref: int (x - p)(x - p)^T dm
    s_ref = s2 - np.outer(ref, first) - np.outer(first, ref) + m * np.outer(ref, ref)
    return m, cg, s_ref


def _rigid_shapes(model: DeckModel, resolved, directions, ref) -> np.ndarray:
    """Interface motion per unit base motion (translation, or rotation about ``ref``) [-] or [m/rad]."""
    out = []
    ref = np.asarray(ref, dtype=float)
    for dr in directions:
        e = np.zeros(3)
        e[_AXIS[dr]] = 1.0
        row = []
        for r in resolved:
            x = np.asarray(model.nodes[r.node], dtype=float)
            for d in r.point.dofs:
                f = np.zeros(3)
                f[_AXIS[d]] = 1.0
                if dr in _TRANSLATIONS:
                    row.append(float(e @ f) if d in _TRANSLATIONS else 0.0)
                else:
                    row.append(float(np.cross(e, x - ref) @ f) if d in _TRANSLATIONS else float(e @ f))
        out.append(row)
    return np.array(out)


def build_deck_carrier(deck_path, interface: Sequence[InterfacePoint], max_frequency_hz: float, *,
                       directions: Sequence[str] = ("x", "y", "z"), base_reference_m=(0.0, 0.0, 0.0),
                       damping=None, damping_model: str | None = None,
                       connection_springs: bool = True, nev: int | None = None, participation: str = "auto",
                       timeout_s: float = 900.0,
                       workdir=None, executable: str | None = None) -> tuple[Carrier, DeckCarrierReport]:
    """Carrier of the user's CalculiX deck at the interface points (module docstring).

    Parameters
    ----------
    deck_path : path
        The ``.inp`` model definition (``*INCLUDE`` files resolved against its folder).
    interface : sequence of InterfacePoint
    max_frequency_hz : float [Hz]
        Keep the modes up to here (e.g. 3x the top analysis frequency).
    directions : base directions among x, y, z, rx, ry, rz
        Participation factors and rigid shapes per direction; rotations about ``base_reference_m``.
    base_reference_m : (3,) [m]
        The point the base rotations turn about.
    damping : float or (n_modes,) sequence, optional
        Modal damping (viscous ratio or loss factor per ``damping_model``). Default: the deck's
        ``*DAMPING, STRUCTURAL`` loss factor, when every material has the same one (hysteretic).
    damping_model : {"viscous", "hysteretic"}, optional
        Default "hysteretic" with the deck's structural damping, else "viscous".
    connection_springs : bool
        A SPRING1 of 1e-3 N/m on interface nodes of shells and beams that have no 1-D element.
    nev : int, optional
        Eigenpairs asked first (default 20); while all lie inside the band the run is repeated with
        the count extrapolated to the top frequency.
    participation : {"auto", "frequency", "steady_state"}
        Where the participation factors come from. ``"auto"``: a modal steady-state step with unit
        gravity for the translational directions (consistent with the static gravity solve, see
        the module docstring), CalculiX's ``*FREQUENCY`` table for the rotational ones (refused on
        decks with elements CalculiX runs as C3D8I). ``"frequency"``: the table for all (as
        :func:`impmob_uq.fe.carrier.compute_carrier`; refused on C3D8I decks).
        ``"steady_state"``: the steady-state step, translations only.
    timeout_s : float [s]
        Per ccx run.
    workdir : path, optional
        Keep the run's files there (deck ``carrier.inp``, ``carrier.dat``) for inspection.

    Returns
    -------
    carrier : Carrier
        DOF labels ``"<point>.<dof>"``, direction labels ``directions``.
    report : DeckCarrierReport

    Raises
    ------
    InputError
        Bad deck or interface (missing node set, point off the mesh, rotations where CalculiX
        has none), zero mass in a base direction, bad damping.
    FEError
        ccx missing, failed or refused the deck (its ``*ERROR`` text), output that fails a check.
    """
    try:
        fmax = float(max_frequency_hz)
    except (TypeError, ValueError):
        fmax = float("nan")
    if not math.isfinite(fmax) or fmax <= 0:
        raise InputError(f"max_frequency_hz: {max_frequency_hz!r}; expected a frequency > 0 Hz")
    dirs = (directions,) if isinstance(directions, str) else tuple(directions)
    bad = [d for d in dirs if d not in DIRECTIONS]
    if not dirs or bad or len(set(dirs)) != len(dirs):
        raise InputError(f"directions: {list(dirs)!r}; expected distinct base directions among {list(DIRECTIONS)}")
    try:
        ref = np.array([float(v) for v in base_reference_m])
    except (TypeError, ValueError):
        ref = np.zeros(0)
    if ref.shape != (3,) or not np.all(np.isfinite(ref)):
        raise InputError(f"base_reference_m: {base_reference_m!r}; expected [x, y, z] in m")
    if damping_model is not None and damping_model not in DAMPING_MODELS:
        raise InputError(f"damping_model: {damping_model!r}; expected one of {DAMPING_MODELS}")
    model = read_deck(deck_path)
    pts = list(interface)
    for p in pts:
        if not isinstance(p, InterfacePoint):
            raise InputError(f"interface: {p!r}; expected InterfacePoint objects")
    resolved = resolve_interface(model, pts)
    # damping default from the deck
    notes: list[str] = []
    if damping is None:
        eta = sorted(set(model.structural_damping))
        if len(eta) == 1 and len(model.structural_damping) >= max(1, model.n_materials):
            damping = eta[0]
            damping_model = damping_model or "hysteretic"
            notes.append(f"damping: loss factor {eta[0]:g} from the deck's *DAMPING, STRUCTURAL")
        else:
            raise InputError(f"damping: not given, and the deck {model.path.name!r} has "
                             + ("no *DAMPING, STRUCTURAL" if not eta else f"several structural loss factors {eta}")
                             + "; expected a modal damping value (and damping_model)")
    damping_model = damping_model or "viscous"
    if participation not in ("auto", "frequency", "steady_state"):
        raise InputError(f"participation: {participation!r}; expected 'auto', 'frequency' or 'steady_state'")
    ssd = _incompatible(model)
    if participation == "frequency" and ssd:
        raise InputError(f"participation: 'frequency' on a deck with {ssd} elements, where CalculiX's *FREQUENCY "
                         "participation factors are wrong; expected 'auto' or 'steady_state'")
    use_ssd = participation != "frequency"
    rot_dirs = [d for d in dirs if d not in _TRANSLATIONS]
    if rot_dirs and (ssd or participation == "steady_state"):
        why = (f"CalculiX's *FREQUENCY participation factors, which are wrong on the deck's {ssd} elements (run as "
               "C3D8I)" if ssd else "the *FREQUENCY table (participation = 'steady_state' gives translations only)")
        raise InputError(f"directions: {list(dirs)}: rotational base directions need {why}; expected translational "
                         "directions only, or S8R/S4R shells and B32/B32R/B31R beams")
    eta_ssd = 0.0
    if use_ssd and model.structural_damping:
        etas = sorted(set(model.structural_damping))
        if len(etas) > 1 or len(model.structural_damping) < model.n_materials:
            # the steady-state step would see non-proportional damping: its modal factors do not
            # give L_n by the one-mode formula
            if ssd or participation == "steady_state":
                raise InputError(f"deck {model.path.name!r}: materials with different structural loss factors "
                                 f"{etas}; expected one for all (the participation factors come from a modal "
                                 "steady-state step)")
            use_ssd = False
            notes.append(f"participation factors from CalculiX's *FREQUENCY table: the materials' structural loss "
                         f"factors differ ({etas}), so the steady-state step cannot give them (the table is off by "
                         "up to 20 % on higher modes of S8R shells, see impmob_uq.fe.user_deck)")
        else:
            eta_ssd = etas[0]
    rows = _dof_rows(resolved)
    labels = [r[0] for r in rows]
    gdirs = [d for d in dirs if d in _TRANSLATIONS]
    conn, conn_notes = _connection_lines(model, resolved) if connection_springs else ([], [])
    notes += conn_notes

    nev = int(nev) if nev is not None else NEV_START
    if nev < 1:
        raise InputError(f"nev: {nev!r}; expected >= 1")
    cpu = wall = 0.0
    while True:
        keep = None if workdir is None else Path(workdir)
        run = run_ccx(_run_deck(model, rows, conn, fmax, nev, gdirs, gdirs if use_ssd else ()), jobname="carrier",
                      timeout_s=timeout_s,
                      executable=executable, keep_dir=keep)
        cpu += run.cpu_s
        wall += run.wall_s
        dat = parse_dat(run.dat)
        numbers, f = _eigen_table(run.dat)
        if numbers.size == 0:
            raise FEError(f"deck {model.path.name!r}: no eigenvalue table in the .dat output (no mode below "
                          f"{fmax:g} Hz?)")
        n = numbers.size
        if numbers[-1] < nev:  # at least one computed eigenpair lies above the band
            break
        if nev >= NEV_MAX:
            raise FEError(f"deck {model.path.name!r}: all {nev} eigenpairs lie below {fmax:g} Hz; lower "
                          "max_frequency_hz (modes may be missing)")
        # every eigenpair inside the band: extrapolate the mode count to the top frequency (linear in
        # f, as for plates; 1.3x margin), at least 10 more
        nev = min(NEV_MAX, max(nev + 10, int(math.ceil(1.3 * numbers.size * fmax / max(f[-1], 1e-9))) + 6))
    if numbers[0] > 1:
        notes.append(f"ARPACK returned {int(numbers[0]) - 1} eigenpair(s) below 0 Hz (mechanisms or junk modes of "
                     "the model); they are not carrier modes and were left out")
    if not dat.participation or dat.participation[0].shape[0] < numbers[-1] or not dat.effective_mass \
            or dat.effective_mass[0].shape[0] < numbers[-1]:
        raise FEError(f"deck {model.path.name!r}: participation / effective mass tables missing or short in the .dat")
    # the tables list every computed eigenpair in mode-number order (1..nev)
    part0 = dat.participation[0][numbers - 1]
    meff0 = dat.effective_mass[0][numbers - 1]
    scale = float(np.max(meff0[:, :3])) if np.max(meff0[:, :3]) > 0 else 1.0
    norm_err = float(np.max(np.abs(part0[:, :3] ** 2 - meff0[:, :3])) / scale)
    if norm_err > 1e-4:
        raise FEError(f"deck {model.path.name!r}: the mode shapes are not mass-normalized (max |L^2 - m_eff| / m_eff "
                      f"= {norm_err:.3g})")
    mass, cg, s_ref = _rigid_body_mass(model, _read_emas(run.dat), ref)
    if use_ssd:
        # L_n = q_n (omega_n^2 (1 + j eta) - omega^2) from the modal factors q_n of a unit gravity load
        tabs = _ssd_factors(run.dat)
        if len(tabs) != 2 * len(gdirs) or any(tb.shape[0] < numbers[-1] for tb in tabs):
            raise FEError(f"deck {model.path.name!r}: {len(tabs)} steady-state participation tables; expected "
                          f"{2 * len(gdirs)} with {int(numbers[-1])} modes each")
        part0 = part0.copy()
        w = 2 * np.pi * SSD_FREQUENCY_HZ
        for k, d in enumerate(gdirs):
            tb = tabs[2 * k][numbers - 1]
            if not np.array_equal(tb[:, 0].astype(int), numbers):
                raise FEError(f"deck {model.path.name!r}: the steady-state table does not list the modes 1..nev in order")
            wn2 = (2 * np.pi * f) ** 2
            lc = (tb[:, 2] + 1j * tb[:, 3]) * (wn2 * (1 + 1j * eta_ssd) - w**2)
            if np.max(np.abs(lc.imag)) > 1e-3 * max(np.max(np.abs(lc.real)), 1e-300):
                raise FEError(f"deck {model.path.name!r}: the steady-state participation factors along {d} are not "
                              "real (non-uniform damping?)")
            part0[:, _AXIS[d]] = lc.real
        notes.append(f"participation factors along {gdirs} from a modal steady-state step with unit gravity"
                     + (f" (CalculiX's *FREQUENCY factors are wrong on the deck's {ssd} elements)" if ssd else "")
                     + (f"; along {rot_dirs} from the *FREQUENCY table" if rot_dirs else ""))
    if any(model.point_masses):
        notes.append(f"{len(model.point_masses)} *MASS element(s) counted as point masses (rotary inertia left out "
                     "of the rigid-body inertia)")
    # participation per base direction (rotations shifted to the reference point)
    cols, rigid, kept, resid = [], {}, {}, {}
    ltr = part0[:, :3]
    for d in dirs:
        a = _AXIS[d]
        e = np.zeros(3)
        e[a] = 1.0
        if d in _TRANSLATIONS:
            col = part0[:, a]
            mr = mass
        else:
            col = part0[:, 3 + a] - ltr @ np.cross(e, ref)
            mr = float(np.trace(s_ref) - s_ref[a, a])
        cols.append(col)
        rigid[d] = mr
        k = float(np.sum(col ** 2)) / mr
        if k > 1 + 1e-4:
            raise FEError(f"deck {model.path.name!r}: the effective masses of the kept modes along {d} sum to "
                          f"{100 * k:.2f} % of the carrier's rigid-body {'mass' if d in _TRANSLATIONS else 'inertia'} "
                          f"{mr:.6g}; expected at most 100 %")
        kept[d], resid[d] = k, max(0.0, 1.0 - k)
    # shapes
    modes = dat.mode_displacements[0]
    missing = [int(k) for k in numbers if k not in modes]
    if missing:
        raise FEError(f"deck {model.path.name!r}: no mode shape printed for modes {missing[:5]} (of {n})")
    phi = np.array([[modes[int(k)][node][c] for _, node, c in rows] for k in numbers])
    # compliance
    blocks = dat.static_displacements
    if len(blocks) != len(rows) + len(gdirs):
        raise FEError(f"deck {model.path.name!r}: {len(blocks)} static result blocks; expected {len(rows)} unit loads "
                      f"and {len(gdirs)} gravity loads")
    g = np.array([[blocks[j][node][c] for j in range(len(rows))] for _, node, c in rows])
    gmax = float(np.max(np.abs(g)))
    if not gmax > 0:
        raise FEError(f"deck {model.path.name!r}: the unit loads moved no interface DOF (compliance all zero)")
    asym = float(np.max(np.abs(g - g.T)) / gmax)
    if asym > 1e-4:
        raise FEError(f"deck {model.path.name!r}: static compliance not symmetric (relative asymmetry {asym:.3g})")
    g = 0.5 * (g + g.T)
    nif = sorted({node for _, node, _ in rows})
    grav_ratio = {}
    w2 = (2 * np.pi * f) ** 2
    for k, d in enumerate(gdirs):
        u = np.array([blocks[len(rows) + k][node] for node in nif])
        ud = np.array([blocks[len(rows) + k][node][c] for _, node, c in rows])
        if np.max(np.abs(ud)) > 1e-9 * gmax * mass:
            i = int(np.argmax(np.abs(ud)))
            grav_ratio[d] = float(np.sum(phi[:, i] * cols[dirs.index(d)] / w2) / ud[i])
        if not np.max(np.abs(u)) > 1e-9 * gmax * mass:
            raise InputError(f"directions: {d!r}: the deck {model.path.name!r} has zero mass free to move in this base "
                             f"direction (a unit gravity load along {d} moves no interface node: the boundary holds "
                             f"every node in {d}); expected base directions the carrier can move in")
    ev = np.linalg.eigvalsh(g)
    if not ev[0] > 1e-12 * ev[-1]:
        diag = np.diag(g)
        weak = [labels[i] for i in range(len(labels)) if not diag[i] > 1e-12 * gmax]
        raise FEError(f"deck {model.path.name!r}: static compliance G is not positive definite (eigenvalues "
                      f"{ev[0]:.3g} .. {ev[-1]:.3g})" + (f"; DOFs {weak} do not move under their own unit load (held "
                                                          "by the boundary, or a rotation a rigid body over collinear "
                                                          "nodes leaves undetermined)" if weak else
                                                          "; two interface DOFs move identically (a rigid tie)"))
    damp = np.broadcast_to(np.asarray(damping, dtype=float), (n,)) if np.ndim(damping) == 0 else np.asarray(
        damping, dtype=float)
    if damp.shape != (n,):
        raise InputError(f"damping: {np.shape(damping)} values for {n} modes; expected one value or one per mode")
    try:
        car = Carrier(natural_frequency_hz=f, damping=damp, mode_shapes=phi, participation=np.column_stack(cols),
                      rigid_shapes=_rigid_shapes(model, resolved, dirs, ref), mass_kg=mass,
                      damping_model=damping_model, static_compliance=g, dof_labels=tuple(labels),
                      direction_labels=dirs)
    except InputError as exc:
        raise FEError(f"deck {model.path.name!r}: the carrier read from CalculiX fails a check: {exc}") from None
    report = DeckCarrierReport(
        deck=str(model.path), files=deck_files_digest(model), nodes={r.point.name: r.node for r in resolved},
        rot_nodes={r.point.name: r.rot_node for r in resolved if r.rot_node is not None},
        distances_m={r.point.name: r.distance_m for r in resolved}, n_modes=int(n), nev=int(nev),
        max_frequency_hz=fmax, top_mode_hz=float(f[-1]), rigid_mass_kg=rigid, kept_fraction=kept,
        residual_fraction=resid, mass_kg=mass, centre_of_gravity_m=tuple(float(v) for v in cg), normalization_error=norm_err, compliance_asymmetry=asym,
        compliance_eigenvalues=(float(ev[0]), float(ev[-1])), gravity_modal_ratio=grav_ratio,
        element_types=model.element_types, notes=notes,
        cpu_s=cpu, wall_s=wall, ccx_version=ccx_version(executable))
    return car, report
