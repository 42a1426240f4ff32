"""Effective-mass tables of equipment units: CSV and NPZ files.

A table lists the unit's fixed-interface modes about its reference point
(:mod:`impmob_uq.equipment.effective_mass`):

CSV (one row per mode; lines starting with ``#`` are comments, e.g. ``# provenance: ...``)

==========================  ===============================================================
column                      meaning
==========================  ===============================================================
``frequency_hz``            natural frequency [Hz], > 0 (required)
``participation_x`` ...     the participation vector L_n about the reference point, one column
``participation_rz``        per DOF x, y, z [kg^0.5] and rx, ry, rz [kg^0.5 m]; at least one; a
                            column left out is zero
``q`` or ``damping``        Q, or the viscous damping ratio, per mode (optional: else the
                            study's ``q``/``damping``)
``mode``                    mode label (optional, text)
==========================  ===============================================================

NPZ: arrays ``frequency_hz`` (n,), ``participation`` (n, 6) (columns x, y, z, rx, ry, rz),
optional ``q`` or ``damping`` (n,), optional ``mode_labels`` (n,) of strings.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..equipment.rigid import RIGID_DOFS
from ..errors import InputError

PARTICIPATION_COLUMNS = tuple(f"participation_{d}" for d in RIGID_DOFS)


@dataclass(frozen=True)
class EffectiveMassTable:
    """The modes of an effective-mass table.

    Attributes
    ----------
    frequency_hz : (n,) [Hz]
    participation : (n, 6) [kg^0.5, kg^0.5 m], columns x, y, z, rx, ry, rz
    damping_ratio : (n,) or None (viscous damping ratios; from ``q`` as 1 / (2 Q))
    mode_labels : tuple of str or None
    """

    frequency_hz: np.ndarray
    participation: np.ndarray
    damping_ratio: np.ndarray | None = None
    mode_labels: tuple[str, ...] | None = None

    @property
    def n_modes(self) -> int:
        return int(self.frequency_hz.shape[0])


def _check(name: str, f, ln, damping, labels) -> EffectiveMassTable:
    f = np.asarray(f, dtype=float)
    ln = np.asarray(ln, dtype=float)
    if f.ndim != 1 or f.size == 0:
        raise InputError(f"{name}: frequency_hz has shape {f.shape}; expected one frequency per mode")
    if ln.shape != (f.size, 6):
        raise InputError(f"{name}: participation has shape {ln.shape}; expected ({f.size}, 6), columns "
                         f"{list(RIGID_DOFS)}")
    bad = np.flatnonzero(~np.isfinite(f) | (f <= 0))
    if bad.size:
        raise InputError(f"{name}: frequency_hz {float(f[bad[0]])!r} in mode {bad[0] + 1}; expected finite frequencies "
                         "> 0 Hz")
    bad = np.argwhere(~np.isfinite(ln))
    if bad.size:
        raise InputError(f"{name}: participation of mode {bad[0, 0] + 1}, {RIGID_DOFS[bad[0, 1]]} is not finite; "
                         "expected numbers")
    if damping is not None:
        damping = np.asarray(damping, dtype=float)
        bad = np.flatnonzero(~np.isfinite(damping) | (damping <= 0))
        if bad.size:
            raise InputError(f"{name}: q or damping {float(damping[bad[0]])!r} in mode {bad[0] + 1}; expected "
                             "values > 0")
    return EffectiveMassTable(f, ln, damping, None if labels is None else tuple(str(s) for s in labels))


def read_effective_mass_table(path) -> EffectiveMassTable:
    """Read an effective-mass table from a CSV or NPZ file (module docstring).

    Raises
    ------
    InputError
        A missing file, missing or unknown columns/arrays, non-numeric or non-finite cells,
        frequencies <= 0, q and damping both given (each message names the file and the field).
    """
    path = Path(path)
    name = path.name
    if not path.is_file():
        raise InputError(f"effective-mass table {str(path)!r}: not found")
    if path.suffix.lower() == ".npz":
        try:
            data = np.load(path, allow_pickle=False)
        except (OSError, ValueError) as exc:
            raise InputError(f"{name}: does not read as NPZ ({exc})") from None
        with data:
            keys = set(data.files)
            missing = [k for k in ("frequency_hz", "participation") if k not in keys]
            unknown = sorted(keys - {"frequency_hz", "participation", "q", "damping", "mode_labels"})
            if missing or unknown:
                raise InputError(f"{name}: arrays {sorted(keys)}; expected frequency_hz, participation (n, 6) and "
                                 f"optionally q or damping, mode_labels (missing {missing}, unknown {unknown})")
            if "q" in keys and "damping" in keys:
                raise InputError(f"{name}: both q and damping; expected one of them")
            damping = 0.5 / data["q"] if "q" in keys else (data["damping"] if "damping" in keys else None)
            if "q" in keys and np.any(np.asarray(data["q"], dtype=float) <= 0):
                raise InputError(f"{name}: q {data['q'].tolist()}; expected values > 0")
            labels = data["mode_labels"].tolist() if "mode_labels" in keys else None
            return _check(name, data["frequency_hz"], data["participation"], damping, labels)
    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{name}: does not read as CSV ({exc})") from None
    df.columns = [str(c).strip() for c in df.columns]
    allowed = {"frequency_hz", "q", "damping", "mode", *PARTICIPATION_COLUMNS}
    unknown = [c for c in df.columns if c not in allowed]
    have = [c for c in PARTICIPATION_COLUMNS if c in df.columns]
    if "frequency_hz" not in df.columns or not have or unknown:
        raise InputError(f"{name}: columns {list(df.columns)}; expected frequency_hz, participation_<dof> for dof "
                         f"in {list(RIGID_DOFS)} (at least one), optionally q or damping and mode"
                         + (f" (unknown {unknown})" if unknown else ""))
    if "q" in df.columns and "damping" in df.columns:
        raise InputError(f"{name}: both q and damping columns; expected one of them")
    if len(df) == 0:
        raise InputError(f"{name}: no rows; expected one row per mode")
    num_cols = [c for c in df.columns if c != "mode"]
    num = df[num_cols].apply(pd.to_numeric, errors="coerce")
    bad = np.argwhere(num.isna().to_numpy())
    if bad.size:
        r, c = bad[0]
        raise InputError(f"{name}: row {r + 1}, column {num_cols[c]!r}: {df[num_cols[c]].iloc[r]!r} is blank or not a "
                         "number; expected a number in every cell")
    ln = np.zeros((len(df), 6))
    for j, c in enumerate(PARTICIPATION_COLUMNS):
        if c in num.columns:
            ln[:, j] = num[c].to_numpy(float)
    damping = None
    if "q" in num.columns:
        q = num["q"].to_numpy(float)
        if np.any(q <= 0):
            raise InputError(f"{name}: q {float(q[q <= 0][0])!r}; expected values > 0")
        damping = 0.5 / q
    elif "damping" in num.columns:
        damping = num["damping"].to_numpy(float)
    labels = df["mode"].astype(str).str.strip().tolist() if "mode" in df.columns else None
    return _check(name, num["frequency_hz"].to_numpy(float), ln, damping, labels)


def write_effective_mass_table(path, table: EffectiveMassTable, provenance: str | None = None) -> Path:
    """Write ``table`` as CSV (``.csv``) or NPZ (``.npz``); a CSV gets ``# provenance: ...`` first."""
    path = Path(path)
    if path.suffix.lower() == ".npz":
        arrays = {"frequency_hz": table.frequency_hz, "participation": table.participation}
        if table.damping_ratio is not None:
            arrays["damping"] = table.damping_ratio
        if table.mode_labels is not None:
            arrays["mode_labels"] = np.array(table.mode_labels)
        np.savez(path, **arrays)
        return path
    cols = {}
    if table.mode_labels is not None:
        cols["mode"] = list(table.mode_labels)
    cols["frequency_hz"] = table.frequency_hz
    if table.damping_ratio is not None:
        cols["damping"] = table.damping_ratio
    for j, c in enumerate(PARTICIPATION_COLUMNS):
        cols[c] = table.participation[:, j]
    with open(path, "w", encoding="utf-8", newline="") as fh:
        if provenance:
            fh.write(f"# provenance: {provenance}\n")
        pd.DataFrame(cols).to_csv(fh, index=False, float_format="%.17g")
    return path
