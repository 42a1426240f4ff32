"""Carrier cache: an FE-built carrier kept as a carrier file, keyed by what it was built from.

A carrier built from the analyst's FE model (:func:`impmob_uq.fe.user_deck.build_deck_carrier`,
or another builder such as the Nastran readers) is written as a carrier file
(:mod:`impmob_uq.io.carrier_file`) named ``<stem>-<key[:16]>.json`` in the cache folder. The key
is the SHA-256 of a canonical JSON of the key parts: the content hash of the deck and of every
``*INCLUDE`` (so an edited include rebuilds), the interface spec, the top frequency, the base
directions and reference point, the damping, the ccx version, the cache format, the builder's
version and the route its participation factors take (``participation_route``: a carrier built
before a change of route is rebuilt, not reused). The file's
metadata repeats the full key; a file whose key does not match is rebuilt. A UQ run therefore
never reruns FE once the carrier is built: the study loader finds the file and reads it. On a
machine without ccx, a cached carrier whose key parts match but for the ccx version is used.

Files are written atomically (temporary file + rename), so an interrupted build leaves no
half-written carrier behind.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from ..errors import FEError, InputError
from ..model import Carrier
from .carrier_file import read_carrier, write_carrier

__all__ = ["CACHE_FORMAT", "DEFAULT_CACHE_DIR", "cache_key", "cache_path", "cached_carrier", "deck_key_parts",
           "cached_deck_carrier"]

#: bumped when what a cached carrier holds changes (old files are rebuilt)
CACHE_FORMAT = "impmob_uq.carrier_cache/1"
#: folder name beside the study (git-ignored)
DEFAULT_CACHE_DIR = ".carrier_cache"


def _canonical(obj) -> str:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), default=str)


def cache_key(parts: dict) -> str:
    """SHA-256 (hex) of the canonical JSON of ``parts`` and the cache format."""
    return hashlib.sha256(_canonical({"format": CACHE_FORMAT, **parts}).encode()).hexdigest()


def _safe_stem(stem: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in str(stem)) or "carrier"


def cache_path(cache_dir, stem: str, key: str) -> Path:
    return Path(cache_dir) / f"{_safe_stem(stem)}-{key[:16]}.json"


def cached_carrier(cache_dir, stem: str, parts: dict, build: Callable[[], tuple[Carrier, dict]], *,
                   rebuild: bool = False) -> tuple[Carrier, dict, bool]:
    """The carrier of key ``parts``: read from the cache, or built by ``build()`` and written.

    Parameters
    ----------
    cache_dir : path
        Cache folder (created when a carrier is written).
    stem : str
        File-name stem (e.g. the deck's name).
    parts : dict
        What the carrier depends on (JSON-serializable).
    build : callable
        ``build() -> (carrier, metadata)``; called on a miss.
    rebuild : bool
        Build even when a matching file exists.

    Returns
    -------
    carrier, metadata, hit
        ``metadata`` is the file's metadata plus ``"cache_path"`` (the file); ``hit`` is True
        when the carrier came from the cache.
    """
    key = cache_key(parts)
    path = cache_path(cache_dir, stem, key)
    if path.is_file() and not rebuild:
        try:
            carrier, meta = read_carrier(path)
        except InputError:
            carrier, meta = None, {}
        if carrier is not None and meta.get("cache_key") == key:
            return carrier, {**meta, "cache_path": str(path)}, True
    carrier, meta = build()
    meta = {**meta, "cache_key": key, "cache_key_parts": parts}
    write_carrier(path, carrier, meta)
    return carrier, {**meta, "cache_path": str(path)}, False


def _match_without_version(cache_dir, stem: str, parts: dict):
    """A cached carrier whose key parts equal ``parts`` but for the ccx version, or None."""
    want = {k: v for k, v in parts.items() if k != "ccx_version"}
    for path in sorted(Path(cache_dir).glob(f"{_safe_stem(stem)}-*.json")):
        try:
            carrier, meta = read_carrier(path)
        except InputError:
            continue
        got = meta.get("cache_key_parts")
        if isinstance(got, dict) and meta.get("cache_key") == cache_key(got) \
                and json.loads(_canonical({k: v for k, v in got.items() if k != "ccx_version"})) \
                == json.loads(_canonical(want)):
            return carrier, {**meta, "cache_path": str(path)}, True
    return None


def deck_key_parts(deck_path, interface: Sequence, max_frequency_hz: float, *, directions, base_reference_m,
                   damping, damping_model, ccx_version: str, **options) -> dict:
    """Key parts of a carrier built from a CalculiX deck: the content of the deck and of its includes,
    the interface spec, the analysis settings and the ccx version."""
    from ..fe.user_deck import BUILDER_VERSION, PARTICIPATION_ROUTE, deck_files_digest

    return {
        "builder": f"impmob_uq.fe.user_deck.build_deck_carrier/{BUILDER_VERSION}",
        "participation_route": PARTICIPATION_ROUTE,
        "files": [list(f) for f in deck_files_digest(deck_path)],
        "interface": [p.spec() for p in interface],
        "max_frequency_hz": float(max_frequency_hz),
        "directions": list(directions),
        "base_reference_m": [float(v) for v in base_reference_m],
        "damping": None if damping is None else np.asarray(damping, dtype=float).tolist(),
        "damping_model": damping_model,
        "ccx_version": ccx_version,
        "options": {k: options[k] for k in sorted(options)},
    }


def cached_deck_carrier(deck_path, interface: Sequence, max_frequency_hz: float, *, cache_dir=None,
                        directions=("x", "y", "z"), base_reference_m=(0.0, 0.0, 0.0), damping=None,
                        damping_model: str | None = None, timeout_s: float = 900.0, rebuild: bool = False,
                        executable: str | None = None, **options) -> tuple[Carrier, dict, bool]:
    """:func:`~impmob_uq.fe.user_deck.build_deck_carrier` through the cache.

    ``cache_dir`` defaults to ``.carrier_cache/`` beside the deck. ``options`` (e.g. ``nev``,
    ``connection_springs``) are passed to the builder and are part of the key. The metadata holds
    the build report (``"report"``: :meth:`DeckCarrierReport.as_metadata`, ``"report_lines"``: the
    printed checks) of the run that built the file.
    """
    from ..fe.calculix import ccx_version
    from ..fe.user_deck import build_deck_carrier

    deck_path = Path(deck_path).expanduser()
    if not deck_path.is_file():
        raise InputError(f"deck {str(deck_path)!r}: not found; expected a CalculiX .inp file")
    cache_dir = Path(cache_dir) if cache_dir is not None else deck_path.resolve().parent / DEFAULT_CACHE_DIR
    try:
        version = ccx_version(executable)
    except FEError:
        # no ccx here (e.g. a compute node): a carrier built elsewhere from the same inputs will do
        parts = deck_key_parts(deck_path, interface, max_frequency_hz, directions=directions,
                               base_reference_m=base_reference_m, damping=damping, damping_model=damping_model,
                               ccx_version=None, **options)
        found = _match_without_version(cache_dir, deck_path.stem, parts) if not rebuild else None
        if found is None:
            raise
        return found
    parts = deck_key_parts(deck_path, interface, max_frequency_hz, directions=directions,
                           base_reference_m=base_reference_m, damping=damping, damping_model=damping_model,
                           ccx_version=version, **options)

    def build():
        car, rep = build_deck_carrier(deck_path, interface, max_frequency_hz, directions=directions,
                                      base_reference_m=base_reference_m, damping=damping,
                                      damping_model=damping_model, timeout_s=timeout_s, executable=executable,
                                      **options)
        return car, {"source": "CalculiX deck (impmob_uq.fe.user_deck.build_deck_carrier)",
                     "provenance": f"fe_model: the analyst's CalculiX deck {deck_path.name}",
                     "report": rep.as_metadata(), "report_lines": rep.lines()}

    return cached_carrier(cache_dir, deck_path.stem, parts, build, rebuild=rebuild)
