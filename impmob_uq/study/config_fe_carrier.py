"""``[carrier]`` from the analyst's own FE model (CalculiX deck, Nastran deck or Nastran OP2).

:func:`read_fe_carrier` reads the keys of its kinds, records every problem on the table and
returns ``(carrier, metadata)`` or ``(None, {})``; metadata may hold ``"_source"`` (the path
shown as the carrier's source). The keys are documented in ``docs/study_file_fe_carrier.md``.

Kind ``"calculix"``: the user's ``.inp`` (``deck``) with interface points ``[[carrier.interface]]``
(``name``, one of ``node`` / ``node_set`` / ``position_m``, ``dofs``, ``tolerance_m``); the
carrier is built by :func:`impmob_uq.fe.user_deck.build_deck_carrier` through the carrier
cache (:mod:`impmob_uq.io.carrier_cache`, ``cache_dir``, default ``.carrier_cache/`` beside the
study), so ccx runs once per deck content and settings. Units attach by the labels
``"<point>.<dof>"``.

Kind ``"nastran_bdf"`` with ``conm2 = "units"``: the deck is converted without its CONM2s
(``convert_bdf(conm2="skip")``, :attr:`~impmob_uq.fe.nastran_bdf.BdfConversion.conm2`), and each
CONM2 becomes either the anchor of the ``[[units]]`` entry that names it (``conm2 = <eid>``,
:class:`Conm2Anchor`: the unit's interface point is the CONM2's grid, its mass is checked against
the CONM2's, :func:`check_anchor_mass`) or a rigid unit at its grid (mass, CG offset and inertia
about the grid on the DOFs the grid has in the CalculiX model: x, y, z, and rx, ry, rz on an RBE2
independent grid). What was made is :class:`Conm2Units` (metadata key ``"_conm2"``).
"""

from __future__ import annotations

import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FEError, InputError
from ..model import DAMPING_MODELS
from .config_reader import MISSING, Problems, Table

#: carrier kinds read here
FE_CARRIER_KINDS: tuple[str, ...] = ("calculix", "nastran_bdf", "nastran_op2")
#: keys those kinds use beyond the common ones of config_system
FE_CARRIER_KEYS: tuple[str, ...] = ("deck", "interface", "directions", "base_reference_m", "cache_dir",
                                    "timeout_s", "units", "conm2", "conm2_names", "static_op2", "bdf")
#: what ``[carrier] conm2`` can be for a Nastran deck
CONM2_CHOICES: tuple[str, ...] = ("mass", "skip", "units")
#: an anchored unit's mass against its CONM2's (relative difference): a note above the first, an
#: error above the second (a wrong eid or a unit-system slip: the study would use the unit's mass
#: where the deck has another box)
CONM2_MASS_NOTE = 1e-3
CONM2_MASS_ERROR = 0.20
_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_\-]*$")
_ROTATIONS = ("rx", "ry", "rz")


@dataclass(frozen=True)
class Conm2Anchor:
    """A ``[[units]]`` entry that stands for a CONM2 of the deck (``conm2 = <eid>``).

    ``unit``: its name; ``path``: its table's key path (for messages); ``eid``: the CONM2;
    ``dofs``: the unit's carrier DOF labels ``"<point>.<dof>"`` (one point: it is placed at the
    CONM2's grid; several, a unit on feet: they are ``[[carrier.interface]]`` points).
    """

    unit: str
    path: str
    eid: int
    dofs: tuple[str, ...]

    @property
    def single_point(self) -> str | None:
        """The unit's one point, or None for a unit on several points."""
        pts = {d.rsplit(".", 1)[0] for d in self.dofs}
        return pts.pop() if len(pts) == 1 and all("." in d for d in self.dofs) else None


@dataclass
class Conm2Units:
    """What ``conm2 = "units"`` made of the deck's CONM2s.

    ``rigid``: the rigid units (one per CONM2 grid no unit anchors, CONM2s on one grid merged);
    ``anchors``: unit name -> ``{"eid", "grid", "mass_kg", "position_m"}`` (the grid's position
    [m]); ``provenance``: (unit name, value) per rigid unit; ``notes``; ``summary`` (metadata).
    """

    rigid: list = field(default_factory=list)
    anchors: dict = field(default_factory=dict)
    provenance: list = field(default_factory=list)
    notes: list = field(default_factory=list)
    summary: dict = field(default_factory=dict)


def check_anchor_mass(unit, anchor: dict) -> tuple[str | None, str | None]:
    """``(problem, note)`` of an anchored unit's mass against its CONM2's (:data:`CONM2_MASS_NOTE`,
    :data:`CONM2_MASS_ERROR`); the study uses the unit's mass, the CONM2's is out of the model."""
    from .config_units import unit_mass_kg

    m_unit, m_c = unit_mass_kg(unit), float(anchor["mass_kg"])
    eid = anchor["eid"]
    if m_unit is None:
        return None, (f"the unit states no mass (total_mass_kg): not checked against CONM2 {eid}'s {m_c:.6g} kg, "
                      "which it replaces")
    rel = m_unit / m_c - 1.0
    text = (f"mass {m_unit:.6g} kg against {m_c:.6g} kg of CONM2 {eid} ({100 * rel:+.2f} %), which it replaces "
            "(the study uses the unit's)")
    if abs(rel) > CONM2_MASS_ERROR:
        return (f"{text}; expected them within {100 * CONM2_MASS_ERROR:g} % (the right CONM2? the deck's units? a "
                "'modes' unit without total_mass_kg has only its effective masses)"), None
    if abs(rel) > CONM2_MASS_NOTE:
        return None, text
    return None, None


def refuse_anchors(problems: Problems, anchors, why: str) -> None:
    """Record a problem on every anchored unit (``conm2`` without ``[carrier] conm2 = "units"``)."""
    for a in anchors:
        problems.add(f"{a.path}.conm2", f"{a.eid}: a CONM2 anchor needs [carrier] kind = 'nastran_bdf' with conm2 = "
                     f"'units'; {why}")
#: keys of one ``[[carrier.interface]]`` point
INTERFACE_KEYS: tuple[str, ...] = ("name", "node", "node_set", "position_m", "dofs", "tolerance_m")
#: keys of config_system's [carrier] that an FE kind does not use
_NOT_USED = ("file", "mass_kg")


def _interface(t: Table, required: bool = True):
    from ..fe.user_deck import DOFS, InterfacePoint

    points, paths = [], []
    for it in t.tables("interface", INTERFACE_KEYS, required=required):
        name = it.string("name")
        where = it.exclusive(("node", "node_set", "position_m"), what=" (where the point is)")
        node = node_set = pos = None
        if where == "node":
            node = it.integer("node", ge=1)
        elif where == "node_set":
            node_set = it.string("node_set")
        elif where == "position_m":
            pos = it.number_list("position_m", unit="m", length=3)
        dofs = it.string_list("dofs", ["z"], choices=DOFS)
        tol = it.number("tolerance_m", 1e-3, unit="m", gt=0)
        if dofs is not None and len(set(dofs)) != len(dofs):
            it.add("dofs", f"{dofs}: a DOF given twice; expected distinct DOFs")
            dofs = None
        if None in (name, where, dofs, tol) or (node, node_set, pos) == (None, None, None):
            points.append(None)
            paths.append(it.path)
            continue
        try:
            points.append(InterfacePoint(name, node=node, node_set=node_set, position_m=pos, dofs=tuple(dofs),
                                         tolerance_m=tol))
        except InputError as exc:
            it.add(None, str(exc))
            points.append(None)
        paths.append(it.path)
    return points, paths


def _conm2_names(t: Table, by_eid: dict, anchored: dict) -> tuple[dict, bool]:
    """``[carrier.conm2_names]`` (eid = name) -> ({eid: name} of the good entries, no problems)."""
    raw = t.raw("conm2_names")
    if raw is None:
        return {}, True
    if not isinstance(raw, dict):
        t.add("conm2_names", "expected a table of CONM2 eid = unit name, e.g. [carrier.conm2_names] 6001 = 'OBC'")
        return {}, False
    out, ok = {}, True
    for key, name in raw.items():
        where = f"{t.key('conm2_names')}.{key}"
        try:
            eid = int(str(key).strip())
        except ValueError:
            t.problems.add(where, "expected a CONM2 element id as the key (eid = name)")
            ok = False
            continue
        if eid not in by_eid:
            t.problems.add(where, f"{eid} is not a CONM2 of the deck; its CONM2s are {_ids(by_eid)}")
            ok = False
        elif eid in anchored:
            t.problems.add(where, f"CONM2 {eid} is the anchor of unit {anchored[eid].unit!r} (it takes the unit's "
                           "name); expected only CONM2s that become rigid units")
            ok = False
        elif not isinstance(name, str) or not _NAME_RE.match(name):
            t.problems.add(where, f"{name!r}: expected a unit name of letters, digits, '_' or '-', starting with a "
                           "letter")
            ok = False
        else:
            out[eid] = name
    return out, ok


def _ids(ids) -> str:
    ids = sorted(ids)
    return str(ids) if len(ids) <= 20 else f"{ids[:20]} ... ({len(ids)})"


def _conm2_plan(t: Table, conv, dm, deck_name: str, points, paths, anchors, unit_names):
    """``conm2 = "units"``: the interface points of the CONM2 grids and what becomes of each CONM2.

    Returns ``(points, paths, Conm2Units, rigid unit specs)`` (the points to add after the
    ``[[carrier.interface]]`` ones: the anchored units' in ``[[units]]`` order, then one per grid of
    the other CONM2s in eid order), or None when there are problems (recorded).
    """
    from ..fe.user_deck import InterfacePoint

    by_eid = {int(c[0]): c for c in conv.conm2}
    ok = True
    anchored: dict[int, Conm2Anchor] = {}
    for a in anchors:
        if a.eid not in by_eid:
            t.problems.add(f"{a.path}.conm2", f"{a.eid} is not a CONM2 of the deck {deck_name!r}; its CONM2s are "
                           f"{_ids(by_eid)}")
            ok = False
        elif a.eid in anchored:
            t.problems.add(f"{a.path}.conm2", f"CONM2 {a.eid} is already the anchor of unit {anchored[a.eid].unit!r}; "
                           "expected one unit per CONM2")
            ok = False
        else:
            anchored[a.eid] = a
    names, names_ok = _conm2_names(t, by_eid, anchored)
    ok = ok and names_ok
    on_grid: dict[int, list[int]] = {}
    for eid in sorted(by_eid):
        on_grid.setdefault(int(by_eid[eid][1]), []).append(eid)

    def rotations(grid) -> bool:
        rb = dm.rigid_body_of_ref(grid)
        return rb is not None and rb["rot"] is not None

    c2 = Conm2Units()
    new_points, new_paths, specs = [], [], []
    for a in anchors:
        if anchored.get(a.eid) is not a:
            continue
        eid, grid, mass, cg, _inertia = by_eid[a.eid]
        grid = int(grid)
        pos = np.asarray(dm.nodes[grid], dtype=float)
        c2.anchors[a.unit] = {"eid": a.eid, "grid": grid, "mass_kg": float(mass), "position_m": pos.tolist()}
        point = a.single_point
        if point is None:  # a unit on feet: its points are [[carrier.interface]] points; the CONM2 only leaves
            c2.notes.append(f"units.{a.unit}: a unit on several points; CONM2 {a.eid} (GRID {grid}) is left out of the "
                            "model and replaced by it (its points are the [[carrier.interface]] points it names)")
            continue
        others = [e for e in on_grid[grid] if e != a.eid]
        if others:
            t.problems.add(f"{a.path}.conm2", f"CONM2 {a.eid} shares GRID {grid} with CONM2 {others}; a grid is one "
                           "interface point and its unit stands for one CONM2: expected one CONM2 on the grid (merge "
                           "them in the deck, the unit carrying their mass)")
            ok = False
            continue
        dofs = tuple(d.rsplit(".", 1)[1] for d in a.dofs)
        rots = [d for d in dofs if d in _ROTATIONS]
        if rots and not rotations(grid):
            t.problems.add(f"{a.path}.conm2", f"CONM2 {a.eid}: the unit's DOFs {rots} need rotations at GRID {grid}, "
                           "which has none in the CalculiX model (only an RBE2's independent grid, a *RIGID BODY "
                           "reference with a ROT NODE, has them; an RBE3 reference or a shell grid has translations "
                           "only); expected DOFs among ['x', 'y', 'z'] there")
            ok = False
            continue
        new_points.append(InterfacePoint(point, node=grid, dofs=dofs))
        new_paths.append(a.path)
    taken = set(unit_names)
    for grid, eids in on_grid.items():
        if any(e in anchored for e in eids):
            continue
        rows = [by_eid[e] for e in eids if by_eid[e][2] > 0]
        if not rows:
            c2.notes.append(f"carrier.conm2: CONM2 {eids} (GRID {grid}) without mass: no unit")
            continue
        first = rows[0][0]
        name = names.get(first, f"CONM2_{first}")
        where = f"{t.key('conm2_names')}.{first}" if first in names else t.key("conm2")
        later = [e for e in eids if e != first and e in names]
        if later:
            t.problems.add(f"{t.key('conm2_names')}.{later[0]}", f"CONM2 {later[0]} shares GRID {grid} with CONM2 "
                           f"{first}: one rigid unit (named after CONM2 {first}); expected a name for CONM2 {first} "
                           "only")
            ok = False
        if name in taken:
            t.problems.add(where, f"the rigid unit of CONM2 {first} is named {name!r}, like a [[units]] entry or "
                           "another rigid unit; expected distinct names (give it another in [carrier.conm2_names])")
            ok = False
            continue
        taken.add(name)
        m = float(sum(r[2] for r in rows))
        cg = sum(r[2] * np.asarray(r[3], float) for r in rows) / m
        inertia = np.zeros((3, 3))
        for r in rows:  # each about the common CG (parallel axes)
            d = np.asarray(r[3], float) - cg
            inertia += np.asarray(r[4], float) + r[2] * (d @ d * np.eye(3) - np.outer(d, d))
        pos = np.asarray(dm.nodes[grid], dtype=float)
        rot = rotations(grid)
        dofs = ("x", "y", "z") + (_ROTATIONS if rot else ())
        offset = cg - pos
        if len(rows) > 1:
            c2.notes.append(f"carrier.conm2: CONM2 {[r[0] for r in rows]} on GRID {grid} are one rigid unit {name!r} "
                            f"({m:.6g} kg)")
        if not rot and (np.linalg.norm(offset) > 1e-9 or np.any(np.abs(inertia) > 0)):
            c2.notes.append(
                f"carrier.conm2: rigid unit {name!r} (CONM2 {first}, GRID {grid}): the grid has no rotations in the "
                "CalculiX model (an RBE3 reference or a plain grid; only an RBE2's independent grid has them), so the "
                f"unit is its mass on x, y, z: its CG offset {np.round(offset, 6).tolist()} m and inertia act through "
                "rotations and are not in the model (the coupling m [c]x of the offset and J)")
        new_points.append(InterfacePoint(name, node=grid, dofs=dofs))
        new_paths.append(t.key("conm2"))
        specs.append({"name": name, "point": name, "mass_kg": m, "cg_m": cg, "inertia_kg_m2": inertia,
                      "reference_m": pos, "dofs": dofs})
        eids_text = [r[0] for r in rows] if len(rows) > 1 else first
        c2.provenance.append((name, (f"CONM2 {eids_text} of {deck_name}: {m:.6g} kg at GRID {grid}, rigid on "
                                     f"{list(dofs)}")))
    # a [[carrier.interface]] point on a CONM2 grid, or a name given twice
    grids = {p.node: p.name for p in new_points}
    for p, path in zip(points, paths):
        if p.node is not None and p.node in grids:
            t.problems.add(f"{path}.node", f"{p.node} is the grid of a CONM2, the interface point {grids[p.node]!r} "
                           "with conm2 = 'units'; expected another node (a unit there names the CONM2: conm2 = <eid>)")
            ok = False
    all_names = [p.name for p in points] + [p.name for p in new_points]
    dup = sorted({n for n in all_names if all_names.count(n) > 1})
    if dup:
        t.add("interface", f"point names {dup} are used twice (the [[carrier.interface]] points, the units on CONM2s "
              "and the rigid CONM2 units); expected unique names")
        ok = False
    if not new_points and not points:
        t.add("conm2", f"'units': the deck {deck_name!r} has no CONM2 with mass and there is no [[carrier.interface]] "
              "point; expected one or the other")
        ok = False
    if not ok:
        return None
    rigid_points = new_points[len(new_points) - len(specs):]
    c2.summary = {"rigid": [{"unit": sp["name"], "grid": int(p.node), "mass_kg": float(sp["mass_kg"]),
                             "dofs": list(sp["dofs"])} for sp, p in zip(specs, rigid_points)],
                  "anchors": {u: {"eid": v["eid"], "grid": v["grid"], "mass_kg": v["mass_kg"]}
                              for u, v in c2.anchors.items()}}
    return new_points, new_paths, c2, specs


def _calculix(t: Table, freq, rebuild: bool = False, kind: str = "calculix", anchors=(), unit_names=()):
    from ..fe.user_deck import DIRECTIONS, read_deck
    from ..io.carrier_cache import DEFAULT_CACHE_DIR, cached_deck_carrier

    deck = t.file("deck", what="CalculiX deck" if kind == "calculix" else "Nastran deck")
    units = None
    if kind == "nastran_bdf":
        from ..fe.nastran_bdf import UNIT_SYSTEMS

        units = t.string("units", choices=tuple(UNIT_SYSTEMS))
        conm2 = t.string("conm2", "mass", choices=CONM2_CHOICES)
        if conm2 in ("mass", "skip"):
            refuse_anchors(t.problems, anchors, f"carrier.conm2 is {conm2!r}")
            if t.has("conm2_names"):
                t.add("conm2_names", f"only with conm2 = 'units' (conm2 is {conm2!r})")
    else:
        conm2 = "mass"
        for k, why in (("units", "a CalculiX deck is in SI"), ("conm2", "only a Nastran deck has CONM2 cards"),
                       ("conm2_names", "only a Nastran deck has CONM2 cards")):
            if t.has(k):
                t.add(k, f"not used by a carrier of kind {kind!r} ({why})")
        refuse_anchors(t.problems, anchors, f"the carrier is of kind {kind!r}")
    points, paths = _interface(t, required=conm2 != "units")
    fmax = t.number("max_frequency_hz", MISSING if freq is None else 3.0 * freq.max_hz, unit="Hz", gt=0)
    dirs = t.string_list("directions", ["x", "y", "z"], choices=DIRECTIONS)
    if dirs is not None and len(set(dirs)) != len(dirs):
        t.add("directions", f"{dirs}: a direction given twice; expected distinct base directions")
        dirs = None
    ref = t.number_list("base_reference_m", [0.0, 0.0, 0.0], unit="m", length=3)
    model = t.string("damping_model", None, choices=DAMPING_MODELS)
    dkey = t.exclusive(("damping", "q"), required=False)
    dval = None if dkey is None else t.number(dkey, gt=0)
    timeout = t.number("timeout_s", 900.0, unit="s", gt=0)
    cache_text = t.string("cache_dir", None)
    for k in _NOT_USED:
        if t.has(k):
            t.add(k, f"not used by a carrier of kind {kind!r} (the deck gives the model and its mass)")
    for k in ("static_op2", "bdf"):
        if t.has(k):
            t.add(k, f"not used by a carrier of kind {kind!r} (the FE run gives the compliance and the frames)")
    if deck is None or (not points and conm2 != "units") or None in points or None in (fmax, dirs, ref, timeout) \
            or (dkey is not None and dval is None) or (kind == "nastran_bdf" and None in (units, conm2)):
        return None, {}
    cache_dir = t.base_dir / DEFAULT_CACHE_DIR
    if cache_text is not None:
        cache_dir = Path(cache_text).expanduser()
        if not cache_dir.is_absolute():
            cache_dir = (t.base_dir / cache_dir).resolve()
    bdf = None
    if kind == "nastran_bdf":
        # converted on every load (pyNastran reads the deck, no FE run); the cache is keyed by the
        # converted deck, so ccx runs once per deck content and settings
        from ..fe.nastran_bdf import convert_bdf

        try:  # conm2 = "units": the deck without its CONM2s, as for "skip"; the CONM2s become units below
            conv = convert_bdf(deck, cache_dir / f"{deck.stem}-ccx{'' if conm2 == 'mass' else '-noconm2'}",
                               units=units, conm2="mass" if conm2 == "mass" else "skip")
        except InputError as exc:
            t.add("deck", str(exc))
            return None, {}
        bdf, deck = deck, Path(conv.inp_path)
    try:
        dm = read_deck(deck)
    except InputError as exc:
        t.add("deck", str(exc))
        return None, {}
    c2 = None
    if conm2 == "units":
        plan = _conm2_plan(t, conv, dm, bdf.name, points, paths, anchors, unit_names)
        if plan is None:
            return None, {}
        new_points, new_paths, c2, rigid_specs = plan
        points, paths = points + new_points, paths + new_paths
    beta = t.number("stiffness_damping_beta_s", None, unit="s", gt=0)
    rayleigh = beta is not None and dkey is None  # modal damping of C = beta K: xi_n = beta omega_n / 2
    if rayleigh and model == "hysteretic":
        t.add("damping_model", "'hysteretic' with stiffness_damping_beta_s and no damping value; give damping or "
              "q, or leave damping_model out (viscous, xi_n = beta omega_n / 2)")
        return None, {}
    if model is None and (dkey is not None or rayleigh):
        model = "viscous"
    damping = None
    if dkey == "damping":
        damping = dval
    elif dkey == "q":
        damping = 0.5 / dval if model == "viscous" else 1.0 / dval
    elif rayleigh:
        damping = 0.01  # placeholder of the build; replaced below by beta omega_n / 2
    elif dm.structural_damping and model == "viscous":
        t.add("damping_model", "'viscous' with the deck's *DAMPING, STRUCTURAL and no damping value; give damping "
              "or q, or leave damping_model out (hysteretic, the deck's loss factor)")
        return None, {}
    try:
        carrier, meta, hit = cached_deck_carrier(deck, points, fmax, cache_dir=cache_dir, directions=tuple(dirs),
                                                 base_reference_m=tuple(ref), damping=damping,
                                                 damping_model=model, timeout_s=timeout, rebuild=rebuild)
    except InputError as exc:
        msg = str(exc)
        for p, path in zip(points, paths):
            if msg.startswith(f"interface point {p.name!r}"):
                t.problems.add(path, msg)
                break
        else:
            key = next((k for k in ("directions", "damping", "max_frequency_hz", "base_reference_m", "interface")
                        if msg.startswith(k + ":")), "deck")
            t.add(key, msg.removeprefix(key + ": ") if key != "deck" else msg)
        return None, {}
    except FEError as exc:
        t.add("deck", str(exc))
        return None, {}
    if rayleigh:
        from dataclasses import replace

        carrier = replace(carrier, damping=beta * np.pi * np.asarray(carrier.natural_frequency_hz))
    if c2 is not None:
        from .config_units import rigid_conm2_unit

        for spec in rigid_specs:
            try:
                c2.rigid.append(rigid_conm2_unit(**spec))
            except InputError as exc:
                t.add("conm2", f"CONM2 {spec['name']!r}: {exc}")
                return None, {}
    out = {k: meta[k] for k in ("source", "provenance", "report") if k in meta}
    if bdf is not None:
        out["source"] = f"Nastran deck {bdf.name} ({units}) converted to CalculiX (impmob_uq.fe.nastran_bdf)"
        out["conversion"] = {"units": units, "skipped": dict(conv.skipped), "notes": list(conv.notes),
                             "mass_kg": float(conv.mass_kg)}
    if c2 is not None:
        out["conm2_units"] = c2.summary
        out["_conm2"] = c2
    out["_source"] = bdf if bdf is not None else deck
    out["_build"] = {"hit": hit, "cache_path": meta.get("cache_path"), "report_lines": meta.get("report_lines", [])}
    return carrier, out


def _op2(t: Table, freq):
    """Kind ``"nastran_op2"``: the modes of the user's SOL 103 run (no FE run here)."""
    from ..fe.nastran_bdf import UNIT_SYSTEMS
    from ..fe.user_deck import DIRECTIONS

    path = t.file("deck", what="Nastran OP2 file")
    units = t.string("units", choices=tuple(UNIT_SYSTEMS))
    points, paths = _interface(t)
    fmax = t.number("max_frequency_hz", None if freq is None else 3.0 * freq.max_hz, unit="Hz", gt=0)
    dirs = t.string_list("directions", ["x", "y", "z"], choices=DIRECTIONS)
    ref = t.number_list("base_reference_m", [0.0, 0.0, 0.0], unit="m", length=3)
    model = t.string("damping_model", "viscous", choices=DAMPING_MODELS)
    dkey = t.exclusive(("damping", "q"), required=True, what=" (an OP2 of modes holds no damping)")
    dval = None if dkey is None else t.number(dkey, gt=0)
    mass = t.number("mass_kg", None, unit="kg", gt=0)
    static = t.file("static_op2", None, what="Nastran SOL 101 OP2 file")
    bdf = t.file("bdf", None, what="Nastran deck")
    for k in ("file", "cache_dir", "timeout_s"):
        if t.has(k):
            t.add(k, "not used by a carrier of kind 'nastran_op2' (the OP2 is read, no FE run)")
    iface, ok = {}, True
    for p, where in zip(points, paths):
        if p is None:
            ok = False
        elif p.node is None:
            t.problems.add(where, "an OP2 carrier takes its interface points by node = <GRID id>")
            ok = False
        else:
            iface[p.name] = (p.node, tuple(p.dofs))
    if not ok or None in (path, units, dirs, ref, model, dval) or not iface:
        return None, {}
    damping = dval if dkey == "damping" else (0.5 / dval if model == "viscous" else 1.0 / dval)
    from ..fe.nastran_op2 import carrier_from_op2

    try:
        carrier, _report = carrier_from_op2(path, iface, units=units, max_frequency_hz=fmax, directions=tuple(dirs),
                                            base_reference_m=tuple(ref), damping=damping, damping_model=model,
                                            mass_kg=mass, static_op2=static, bdf_path=bdf)
    except (InputError, FEError) as exc:
        msg = str(exc)
        t.add("static_op2" if msg.startswith("static_op2:") else "deck", msg.removeprefix("static_op2: "))
        return None, {}
    return carrier, {"source": f"Nastran OP2 {path.name} ({units}, impmob_uq.fe.nastran_op2)"
                     + (f" with the static compliance of {static.name}" if static is not None else ""),
                     "_source": path, "report": {"notes": list(_report.notes)}}


def read_fe_carrier(t, kind: str, freq, anchors=(), unit_names=()):
    """Carrier of kind ``kind`` (one of :data:`FE_CARRIER_KINDS`) from table ``t``.

    ``anchors``: the :class:`Conm2Anchor` of every ``[[units]]`` entry with ``conm2 = <eid>``;
    ``unit_names``: the names of the ``[[units]]`` (a rigid CONM2 unit must not take one). With
    ``conm2 = "units"`` the metadata holds ``"_conm2"`` (:class:`Conm2Units`).
    """
    if kind in ("calculix", "nastran_bdf"):
        carrier, meta = _calculix(t, freq, kind=kind, anchors=anchors, unit_names=unit_names)
        meta.pop("_build", None)
        return carrier, meta
    if kind == "nastran_op2":
        for k in ("conm2", "conm2_names"):
            if t.has(k):
                t.add(k, "not used by a carrier of kind 'nastran_op2' (only a Nastran deck's CONM2s can be units)")
        refuse_anchors(t.problems, anchors, "the carrier is of kind 'nastran_op2'")
        return _op2(t, freq)
    t.add("kind", f"{kind!r}: carrier kind not available")
    return None, {}


def build_study_carrier(study, *, out=None, rebuild: bool = False):
    """``impmob-uq carrier build``: build (or find in the cache) the FE carrier of a study file.

    Reads only ``[frequency]`` (for the default top frequency) and ``[carrier]``, and with
    ``conm2 = "units"`` the ``[[units]]`` (their CONM2 anchors place interface points).

    Parameters
    ----------
    study : path
    out : path, optional
        Also write the carrier file here.
    rebuild : bool
        Run the FE model even when the cache holds the carrier.

    Returns
    -------
    carrier : Carrier
    info : dict
        ``"hit"`` (from the cache), ``"cache_path"``, ``"report_lines"`` (the checks of the build:
        modes, effective-mass fractions per direction, G positive definite), ``"written"`` (``out``).

    Raises
    ------
    StudyError
        The study's ``[carrier]`` is not an FE kind, or has problems (every problem listed).
    """
    from ..io.carrier_file import read_carrier, write_carrier
    from .config import StudyError
    from .config_system import (
        _CARRIER_KEYS,
        _UNIT_KEYS,
        _read_unit,
        read_frequency,
        unit_anchors,
    )

    path = Path(study)
    if not path.is_file():
        raise StudyError([f"{str(path)!r}: study file not found"], path)
    try:
        cfg = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError([f"not valid TOML: {exc}"], path) from None
    problems = Problems()
    root = Table(problems, "", {k: v for k, v in cfg.items() if k in ("frequency", "carrier", "units")},
                 ("frequency", "carrier", "units"), base_dir=path.resolve().parent)
    freq = read_frequency(root) if root.has("frequency") else None
    ct = root.table("carrier", _CARRIER_KEYS)
    kind = None if ct is None else ct.raw("kind")
    if ct is not None and kind not in ("calculix", "nastran_bdf"):
        ct.add("kind", f"{kind!r}: 'carrier build' needs a carrier built by CalculiX; expected 'calculix' or "
               "'nastran_bdf'")
    anchors, names = [], []
    if ct is not None and ct.raw("conm2") == "units":  # the units' CONM2 anchors are interface points
        seen: set[str] = set()
        specs = [s for ut in root.tables("units", _UNIT_KEYS) if (s := _read_unit(ut, False, seen)) is not None]
        anchors, names = unit_anchors(specs), [s.name for s in specs]
    carrier, meta = None, {}
    if not problems:
        carrier, meta = _calculix(ct, freq, rebuild=rebuild, kind=kind, anchors=anchors, unit_names=names)
    if problems or carrier is None:
        raise StudyError(problems.items if problems else ["carrier: could not be built"], path)
    info = dict(meta["_build"])
    info["written"] = None
    if out is not None:
        _, full = read_carrier(info["cache_path"])
        info["written"] = write_carrier(out, carrier, full)
    return carrier, info
