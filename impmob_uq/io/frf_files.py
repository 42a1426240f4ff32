"""Measured FRF files: CSV and UFF type 58 (through pyuff, the optional extra ``uff``).

Both readers return an :class:`~impmob_uq.equipment.measured.FrfMatrix` (frequencies, the
(N, d, d) complex matrix, DOF names, quantity). Values are SI: apparent mass [kg, kg m, kg m^2]
(force per acceleration), accelerance its inverse.

CSV (comment lines start with ``#``), one of three layouts:

* matrix: ``frequency_hz`` then ``re:<row>:<col>`` and ``im:<row>:<col>`` for each entry, e.g.
  ``re:z:z, im:z:z, re:x:z, im:x:z, ...``; DOF names are free (``z``, ``rx``, ``A.z``) but hold
  no ``:``. An entry given only as (j, i) is filled by reciprocity (M~_ij = M~_ji, a note says so).
* one DOF, Cartesian: ``frequency_hz, re, im``;
* one DOF, polar: ``frequency_hz, magnitude, phase_deg``.

UFF 58: one data set per matrix entry, function type 4 (frequency response function, or 0
general), response node/direction = row, reference node/direction = column, directions 1-6 =
x, y, z, rx, ry, rz (negative codes: the minus direction, the value's sign follows). DOF names
are the directions when the file holds one node, else ``"<node>.<dir>"``. The quantity comes
from the ordinate numerator/denominator data types (force 9 or 13 per acceleration 12: apparent
mass; acceleration per force: accelerance) when the file states them. Header (151) and units
(164) sets are skipped; any other set type is refused.

A first point at 0 Hz (common in test exports) is dropped with a note: the study grid is
logarithmic.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..equipment.measured import QUANTITIES, FrfMatrix
from ..errors import InputError

UFF_INSTALL_HINT = 'pip install -e ".[uff]"'
UFF_DIRECTIONS = {1: "x", 2: "y", 3: "z", 4: "rx", 5: "ry", 6: "rz"}
#: UFF ordinate specific data types: 9 reaction force, 13 excitation force, 12 acceleration
UFF_FORCE_TYPES = (9, 13)
UFF_ACCELERATION = 12
#: UFF set types that carry no data and are skipped (151 header, 164 units)
UFF_SKIPPED_TYPES = (151, 164)
_ENTRY = re.compile(r"^(re|im):([^:]+):([^:]+)$")


def _drop_zero_frequency(f, v, notes, where):
    if f.size and f[0] == 0.0:
        notes.append(f"{where}: the 0 Hz point dropped (log-frequency grid)")
        return f[1:], v[1:]
    return f, v


# --------------------------------------------------------------------------- CSV
def read_frf_csv(path, *, quantity: str = "apparent_mass", dof: str = "z") -> FrfMatrix:
    """Read a measured FRF matrix from CSV (layouts in the module docstring).

    Parameters
    ----------
    path : str or Path
    quantity : {"apparent_mass", "accelerance"}
    dof : str
        DOF name of a one-DOF file (``re, im`` or ``magnitude, phase_deg`` columns).
    """
    import pandas as pd

    path = Path(path)
    where = f"{path.name!r}"
    if quantity not in QUANTITIES:
        raise InputError(f"FRF file {where}: quantity {quantity!r}; expected one of {QUANTITIES}")
    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True)
    except FileNotFoundError:
        raise InputError(f"FRF file {str(path)!r}: not found") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"FRF file {where}: does not read as CSV ({exc})") from None
    df.columns = [str(c).strip() for c in df.columns]
    if "frequency_hz" not in df.columns:
        raise InputError(f"FRF file {where}: no frequency_hz column; columns are {list(df.columns)}, expected "
                         "frequency_hz then re/im (or magnitude/phase_deg) columns")
    if len(df) < 2:
        raise InputError(f"FRF file {where}: {len(df)} row(s); expected at least 2 frequencies")
    cols = {}
    for c in df.columns:
        num = pd.to_numeric(df[c], errors="coerce").to_numpy(dtype=float)
        blank = df[c].isna().to_numpy()
        bad = np.isnan(num) & ~blank
        if np.any(bad):
            i = int(np.argmax(bad))
            raise InputError(f"FRF file {where}: column {c!r} row {i + 1} is {df[c].iloc[i]!r}; expected a number")
        cols[c] = num
    f = cols.pop("frequency_hz")
    if np.any(np.isnan(f)):
        i = int(np.argmax(np.isnan(f)))
        raise InputError(f"FRF file {where}: frequency_hz is missing in row {i + 1}; expected a frequency in "
                         "every row")
    notes: list[str] = []
    if set(cols) == {"re", "im"}:
        v = (cols["re"] + 1j * cols["im"])[:, None, None]
        dofs = (dof,)
    elif set(cols) == {"magnitude", "phase_deg"}:
        v = (cols["magnitude"] * np.exp(1j * np.deg2rad(cols["phase_deg"])))[:, None, None]
        dofs = (dof,)
    else:
        v, dofs = _csv_matrix(cols, where, notes)
    missing = ~np.isfinite(v)
    if np.any(missing):
        i = int(np.argwhere(missing)[0][0])
        raise InputError(f"FRF file {where}: a value is missing in row {i + 1} ({f[i]:.6g} Hz); expected a value "
                         "in every cell")
    f, v = _drop_zero_frequency(f, v, notes, where)
    return FrfMatrix(f, v, dofs, quantity, f"{path.name} (CSV)", tuple(notes))


def _csv_matrix(cols, where, notes):
    entries: dict[tuple[str, str], dict[str, np.ndarray]] = {}
    order: list[str] = []
    for c, val in cols.items():
        m = _ENTRY.match(c)
        if m is None:
            raise InputError(f"FRF file {where}: column {c!r} is not an entry; expected re:<row>:<col> and "
                             "im:<row>:<col> columns (or re, im / magnitude, phase_deg for one DOF)")
        part, r, k = m.groups()
        entries.setdefault((r, k), {})[part] = val
        for d in (r, k):
            if d not in order:
                order.append(d)
    for (r, k), parts in entries.items():
        if set(parts) != {"re", "im"}:
            lack = ({"re", "im"} - set(parts)).pop()
            raise InputError(f"FRF file {where}: entry ({r}, {k}) has no {lack}:{r}:{k} column; expected both its "
                             "re and im columns")
    d = len(order)
    n = len(next(iter(cols.values())))
    v = np.empty((n, d, d), dtype=complex)
    filled = []
    for i, r in enumerate(order):
        for j, k in enumerate(order):
            if (r, k) in entries:
                p = entries[(r, k)]
            elif (k, r) in entries:
                p = entries[(k, r)]
                filled.append(f"({r}, {k})")
            else:
                raise InputError(f"FRF file {where}: entry ({r}, {k}) is missing (and ({k}, {r}) too); the DOFs "
                                 f"{order} need every entry of the {d} x {d} matrix, or one of each symmetric pair")
            v[:, i, j] = p["re"] + 1j * p["im"]
    if filled:
        notes.append(f"{where}: entries {', '.join(filled)} filled by reciprocity")
    return v, tuple(order)


def write_frf_csv(path, frf: FrfMatrix, *, header: str = "") -> Path:
    """Write ``frf`` in the matrix layout (``re:<row>:<col>``, ``im:<row>:<col>``)."""
    import pandas as pd

    data = {"frequency_hz": frf.frequency_hz}
    for i, r in enumerate(frf.dofs):
        for j, k in enumerate(frf.dofs):
            data[f"re:{r}:{k}"] = frf.values[:, i, j].real
            data[f"im:{r}:{k}"] = frf.values[:, i, j].imag
    path = Path(path)
    with open(path, "w", encoding="utf-8", newline="") as fh:
        for line in header.splitlines():
            fh.write(f"# {line}\n")
        pd.DataFrame(data).to_csv(fh, index=False, float_format="%.17g")
    return path


# --------------------------------------------------------------------------- UFF 58
def _pyuff():
    try:
        import pyuff
    except ImportError as exc:
        raise InputError(f"UFF files need pyuff, which is not installed ({exc}); install it with "
                         f"{UFF_INSTALL_HINT}") from None
    return pyuff


def _uff_quantity(ds, where):
    num, den = int(ds.get("ordinate_spec_data_type", 0)), int(ds.get("orddenom_spec_data_type", 0))
    if num in UFF_FORCE_TYPES and den == UFF_ACCELERATION:
        return "apparent_mass"
    if num == UFF_ACCELERATION and den in UFF_FORCE_TYPES:
        return "accelerance"
    if num == 0 and den == 0:
        return None
    raise InputError(f"UFF file {where}: a data set of ordinate type {num} per {den}; expected force (9 or 13) "
                     "per acceleration (12), apparent mass, or acceleration per force, accelerance")


def read_frf_uff(path, *, quantity: str | None = None) -> FrfMatrix:
    """Read a measured FRF matrix from a UFF file of type-58 data sets (module docstring).

    ``quantity`` (``"apparent_mass"`` or ``"accelerance"``) is needed when the file does not
    state its ordinate data types, and must agree with them when it does.
    """
    pyuff = _pyuff()
    path = Path(path)
    where = f"{path.name!r}"
    if not path.is_file():
        raise InputError(f"UFF file {str(path)!r}: not found")
    if quantity is not None and quantity not in QUANTITIES:
        raise InputError(f"UFF file {where}: quantity {quantity!r}; expected one of {QUANTITIES}")
    try:
        uff = pyuff.UFF(str(path))
        types = [int(t) for t in uff.get_set_types()]
    except Exception as exc:  # pyuff raises bare Exceptions on files it cannot parse
        raise InputError(f"UFF file {where}: does not read as UFF ({exc})") from None
    other = sorted({t for t in types if t != 58 and t not in UFF_SKIPPED_TYPES})
    if other or 58 not in types:
        raise InputError(f"UFF file {where}: holds data set type(s) {sorted(set(types))}; expected type 58 "
                         "(function at nodal DOF) sets only, one per FRF matrix entry")
    try:
        sets = uff.read_sets([i for i, t in enumerate(types) if t == 58])
    except Exception as exc:
        raise InputError(f"UFF file {where}: a type-58 set does not read ({exc})") from None
    sets = [sets] if isinstance(sets, dict) else list(sets)
    found = set()
    entries = {}
    f_ref = None
    for k, ds in enumerate(sets):
        ft = int(ds.get("func_type", 0))
        if ft not in (0, 4):
            raise InputError(f"UFF file {where}: set {k} has function type {ft}; expected 4 (frequency response "
                             "function)")
        q = _uff_quantity(ds, where)
        if q is not None:
            found.add(q)
        x = np.asarray(ds["x"], dtype=float)
        if f_ref is None:
            f_ref = x
        elif x.shape != f_ref.shape or not np.allclose(x, f_ref, rtol=1e-9, atol=0):
            raise InputError(f"UFF file {where}: set {k} has another frequency axis ({x.size} points, "
                             f"{x[0]:.6g}-{x[-1]:.6g} Hz) than set 0 ({f_ref.size} points); expected every entry on "
                             "the same frequencies")
        keys = []
        sign = 1.0
        for node_key, dir_key in (("rsp_node", "rsp_dir"), ("ref_node", "ref_dir")):
            code = int(ds[dir_key])
            if abs(code) not in UFF_DIRECTIONS:
                raise InputError(f"UFF file {where}: set {k} {dir_key} = {code}; expected a direction 1-6 (x, y, z, "
                                 "rx, ry, rz), negative for the minus direction")
            sign *= np.sign(code)
            keys.append((int(ds[node_key]), UFF_DIRECTIONS[abs(code)]))
        key = tuple(keys)
        if key in entries:
            raise InputError(f"UFF file {where}: entry {key[0]} per {key[1]} given twice (set {k}); expected one set "
                             "per matrix entry")
        entries[key] = sign * np.asarray(ds["data"], dtype=complex)
    if len(found) > 1:
        raise InputError(f"UFF file {where}: mixes apparent-mass and accelerance sets; expected one quantity")
    q_file = found.pop() if found else None
    if quantity is None and q_file is None:
        raise InputError(f"UFF file {where}: states no ordinate data types; give quantity = 'apparent_mass' or "
                         "'accelerance'")
    if quantity is not None and q_file is not None and quantity != q_file:
        raise InputError(f"UFF file {where}: holds {q_file} (its ordinate data types) but quantity {quantity!r} was "
                         "given; expected them to agree")
    nodes_dofs = sorted({n for key in entries for n in key}, key=lambda nd: (nd[0], list(UFF_DIRECTIONS.values())
                                                                                  .index(nd[1])))
    one_node = len({n for n, _ in nodes_dofs}) == 1
    names = tuple(d if one_node else f"{n}.{d}" for n, d in nodes_dofs)
    d = len(nodes_dofs)
    v = np.empty((f_ref.size, d, d), dtype=complex)
    notes, filled = [], []
    for i, a in enumerate(nodes_dofs):
        for j, b in enumerate(nodes_dofs):
            if (a, b) in entries:
                v[:, i, j] = entries[(a, b)]
            elif (b, a) in entries:
                v[:, i, j] = entries[(b, a)]
                filled.append(f"({names[i]}, {names[j]})")
            else:
                raise InputError(f"UFF file {where}: entry ({names[i]}, {names[j]}) is missing (and its transpose); "
                                 f"the DOFs {list(names)} need every entry, or one of each symmetric pair")
    if filled:
        notes.append(f"{where}: entries {', '.join(filled)} filled by reciprocity")
    f, v = _drop_zero_frequency(f_ref, v, notes, where)
    return FrfMatrix(f, v, names, quantity or q_file, f"{path.name} (UFF 58)", tuple(notes))


def write_frf_uff(path, frf: FrfMatrix, *, node: int = 1, binary: bool = True) -> Path:
    """Write ``frf`` as UFF 58 sets (one per entry, function type 4, double precision).

    DOF names must be directions (``"z"``) on ``node``, or ``"<node>.<dir>"``. ``binary``
    (the default) keeps every number exactly; ASCII keeps 12 significant digits of the values
    but, on an uneven frequency axis, only 6 of the frequencies (UFF's E13.5 field).
    """
    pyuff = _pyuff()
    inv = {v: k for k, v in UFF_DIRECTIONS.items()}

    def code(name):
        n, _, dname = name.rpartition(".")
        if dname not in inv:
            raise InputError(f"write_frf_uff: DOF {name!r}; expected a direction x, y, z, rx, ry, rz "
                             "(optionally '<node>.<dir>')")
        return (int(n) if n else node), inv[dname]

    num, den = (13, UFF_ACCELERATION) if frf.quantity == "apparent_mass" else (UFF_ACCELERATION, 13)
    path = Path(path)
    if path.exists():
        path.unlink()
    sets = []
    for i, r in enumerate(frf.dofs):
        for j, k in enumerate(frf.dofs):
            (rn, rd), (kn, kd) = code(r), code(k)
            sets.append(pyuff.prepare_58(
                binary=int(bool(binary)), func_type=4, rsp_node=rn, rsp_dir=rd, ref_node=kn, ref_dir=kd,
                id1=f"impmob_uq {frf.quantity} ({r}, {k})", ordinate_spec_data_type=num,
                orddenom_spec_data_type=den, abscissa_spec_data_type=18, abscissa_spacing=0,
                data=np.ascontiguousarray(frf.values[:, i, j]), x=np.asarray(frf.frequency_hz, dtype=float)))
    import gc
    import warnings

    with warnings.catch_warnings():  # pyuff 2.5 leaves its binary-mode file handles to the collector
        warnings.simplefilter("ignore", ResourceWarning)
        pyuff.UFF(str(path)).write_sets(sets, mode="add")
        gc.collect()
    return path
