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
"""

from __future__ import annotations

import tomllib
from pathlib import Path

from ..errors import FEError, InputError
from ..model import DAMPING_MODELS
from .config_reader import MISSING, Problems, Table

#: carrier kinds read here
FE_CARRIER_KINDS: tuple[str, ...] = ("calculix", "nastran_bdf", "nastran_op2")
#: keys those kinds use beyond the common ones of config_system
FE_CARRIER_KEYS: tuple[str, ...] = ("deck", "interface", "directions", "base_reference_m", "cache_dir",
                                    "timeout_s", "units", "conm2")
#: keys of one ``[[carrier.interface]]`` point
INTERFACE_KEYS: tuple[str, ...] = ("name", "node", "node_set", "position_m", "dofs", "tolerance_m")
#: keys of config_system's [carrier] that an FE kind does not use
_NOT_USED = ("file", "mass_kg")


def _interface(t: Table):
    from ..fe.user_deck import DOFS, InterfacePoint

    points, paths = [], []
    for it in t.tables("interface", INTERFACE_KEYS, required=True):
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


def _calculix(t: Table, freq, rebuild: bool = False, kind: str = "calculix"):
    from ..fe.user_deck import DIRECTIONS, read_deck
    from ..io.carrier_cache import DEFAULT_CACHE_DIR, cached_deck_carrier

    deck = t.file("deck", what="CalculiX deck" if kind == "calculix" else "Nastran deck")
    units = None
    if kind == "nastran_bdf":
        from ..fe.nastran_bdf import UNIT_SYSTEMS

        units = t.string("units", choices=tuple(UNIT_SYSTEMS))
        conm2 = t.string("conm2", "mass", choices=("mass", "skip"))
    else:
        conm2 = "mass"
        for k, why in (("units", "a CalculiX deck is in SI"), ("conm2", "only a Nastran deck has CONM2 cards")):
            if t.has(k):
                t.add(k, f"not used by a carrier of kind {kind!r} ({why})")
    points, paths = _interface(t)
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
    if deck is None or not points or None in points or None in (fmax, dirs, ref, timeout) \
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

        try:
            conv = convert_bdf(deck, cache_dir / f"{deck.stem}-ccx{'-noconm2' if conm2 == 'skip' else ''}",
                               units=units, conm2=conm2)
        except InputError as exc:
            t.add("deck", str(exc))
            return None, {}
        bdf, deck = deck, Path(conv.inp_path)
    try:
        dm = read_deck(deck)
    except InputError as exc:
        t.add("deck", str(exc))
        return None, {}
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
        import numpy as np
        from dataclasses import replace

        carrier = replace(carrier, damping=beta * np.pi * np.asarray(carrier.natural_frequency_hz))
    out = {k: meta[k] for k in ("source", "provenance", "report") if k in meta}
    if bdf is not None:
        out["source"] = f"Nastran deck {bdf.name} ({units}) converted to CalculiX (impmob_uq.fe.nastran_bdf)"
        out["conversion"] = {"units": units, "skipped": dict(conv.skipped), "notes": list(conv.notes),
                             "mass_kg": float(conv.mass_kg)}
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
                                            mass_kg=mass)
    except (InputError, FEError) as exc:
        t.add("deck", str(exc))
        return None, {}
    return carrier, {"source": f"Nastran OP2 {path.name} ({units}, impmob_uq.fe.nastran_op2)", "_source": path}


def read_fe_carrier(t, kind: str, freq):
    """Carrier of kind ``kind`` (one of :data:`FE_CARRIER_KINDS`) from table ``t``."""
    if kind in ("calculix", "nastran_bdf"):
        carrier, meta = _calculix(t, freq, kind=kind)
        meta.pop("_build", None)
        return carrier, meta
    if kind == "nastran_op2":
        return _op2(t, freq)
    t.add("kind", f"{kind!r}: carrier kind not available")
    return None, {}


def build_study_carrier(study, *, out=None, rebuild: bool = False):
    """``impmob-uq carrier build``: build (or find in the cache) the FE carrier of a study file.

    Reads only ``[frequency]`` (for the default top frequency) and ``[carrier]``.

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
    from .config_system import _CARRIER_KEYS, read_frequency

    path = Path(study)
    if not path.is_file():
        raise StudyError([f"{str(path)!r}: study file not found"], path)
    try:
        cfg = tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise StudyError([f"not valid TOML: {exc}"], path) from None
    problems = Problems()
    root = Table(problems, "", {k: v for k, v in cfg.items() if k in ("frequency", "carrier")},
                 ("frequency", "carrier"), base_dir=path.resolve().parent)
    freq = read_frequency(root) if root.has("frequency") else None
    ct = root.table("carrier", _CARRIER_KEYS)
    kind = None if ct is None else ct.raw("kind")
    if ct is not None and kind not in ("calculix", "nastran_bdf"):
        ct.add("kind", f"{kind!r}: 'carrier build' needs a carrier built by CalculiX; expected 'calculix' or "
               "'nastran_bdf'")
    carrier, meta = None, {}
    if not problems:
        carrier, meta = _calculix(ct, freq, rebuild=rebuild, kind=kind)
    if problems or carrier is None:
        raise StudyError(problems.items if problems else ["carrier: could not be built"], path)
    info = dict(meta["_build"])
    info["written"] = None
    if out is not None:
        _, full = read_carrier(info["cache_path"])
        info["written"] = write_carrier(out, carrier, full)
    return carrier, info
