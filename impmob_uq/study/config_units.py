"""``[[units]]`` of other kinds than ``"modes"`` (parallel oscillators on one DOF, read by
:mod:`.config_system`): effective-mass tables, Craig-Bampton models, measured apparent mass.

:func:`read_unit_kind` reads one unit table of the given kind, records every problem on the
table and returns a builder, or ``None`` when the table has problems. A builder has

* ``name`` (str), ``path`` (the table's path, for messages), ``n_modes`` (int or None),
* ``dofs``: the carrier interface DOF labels the unit attaches to,
* ``points``: ``[(dof label, [x, y] m)]``, the positions a plate carrier needs (empty otherwise),
* ``build(carrier)`` -> the unit object (raises :class:`~impmob_uq.errors.InputError`).
"""

from __future__ import annotations

#: unit kinds; "modes" is read by config_system itself
UNIT_KINDS: tuple[str, ...] = ("modes",)
#: keys the other kinds use, beyond those of a "modes" unit
UNIT_KIND_KEYS: tuple[str, ...] = ()


def read_unit_kind(t, kind: str, name: str | None, plate: bool):
    """Read a ``[[units]]`` table of kind ``kind`` (not ``"modes"``); see the module docstring."""
    t.add("kind", f"{kind!r}: unit kind not available")
    return None
