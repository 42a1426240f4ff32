"""``[carrier]`` from the analyst's own FE model (CalculiX deck, Nastran deck or Nastran OP2).

:func:`read_fe_carrier` reads the keys of its kinds, records every problem on the table and
returns ``(carrier, metadata)`` or ``(None, {})``; metadata may hold ``"_source"`` (the path
shown as the carrier's source).
"""

from __future__ import annotations

#: carrier kinds read here
FE_CARRIER_KINDS: tuple[str, ...] = ()
#: keys those kinds use beyond the common ones of config_system
FE_CARRIER_KEYS: tuple[str, ...] = ()


def read_fe_carrier(t, kind: str, freq):
    """Carrier of kind ``kind`` (one of :data:`FE_CARRIER_KINDS`) from table ``t``."""
    t.add("kind", f"{kind!r}: carrier kind not available")
    return None, {}
