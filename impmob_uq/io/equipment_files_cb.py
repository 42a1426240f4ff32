"""Craig-Bampton deliveries: Nastran OP4 matrices (through pyNastran), NPZ and CSV files.

Every reader returns a :class:`~impmob_uq.equipment.craig_bampton.CraigBamptonModel`; the
Nastran reader also the boundary geometry (:class:`BoundaryGeometry`) when the punch file is
given, for the rigid-body modes and checks.

* OP4 (:func:`read_craig_bampton_op4`): the reduced stiffness and mass by name (``KAA`` and
  ``MAA`` by default, as Nastran's EXTOP4 writes them), boundary DOFs first. The boundary/modal
  split is ``n_boundary``, or the punch (``.pch``) or assembly (``.asm``) file's EXTRN card
  (grids with their components, then SPOINTs with component 0: the modal coordinates), whose
  GRID and CORD2R cards (read by pyNastran) give each boundary grid's position and output frame.
  Boundary DOF names are ``"<grid>.<dir>"`` (``"20110010.z"``), otherwise ``"b1"``, ``"b2"``, ...
* NPZ (:func:`read_craig_bampton_npz`): arrays ``boundary_mass`` (b, b), ``coupling_mass``
  (b, n_q) or ``participation`` (n_q, b, its transpose), ``modal_frequency_hz`` (n_q,) or
  ``modal_stiffness`` (diag(omega_q^2), (n_q,) or (n_q, n_q)), optional ``boundary_stiffness``
  (b, b) and ``boundary_dofs`` (b,) strings; or the full ``stiffness`` and ``mass`` with
  ``n_boundary``.
* CSV (:func:`read_craig_bampton_csv`): the full reduced mass and stiffness, one square matrix
  per file with a header row of DOF names and the same names in a first column ``dof``;
  boundary DOFs first, modal coordinates named ``q1``, ``q2``, ... (the split).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..equipment.craig_bampton import DIRECTIONS, CraigBamptonModel, rigid_body_modes
from ..errors import InputError
from .nastran import pynastran, quiet


@dataclass(frozen=True)
class BoundaryGeometry:
    """Boundary grids of a Nastran delivery: ids, positions in basic [model length unit] and
    output frames (rows: the frame's axes in basic), with the boundary DOF order."""

    grid_ids: tuple[int, ...]
    positions: np.ndarray  # (P, 3)
    frames: np.ndarray  # (P, 3, 3)
    dof_names: tuple[str, ...]  # "<grid>.<dir>" in matrix order

    def rigid_body_modes(self, dof_names, reference_point=(0.0, 0.0, 0.0)) -> np.ndarray:
        """Phi_r (len(dof_names), 6) of the named boundary DOFs (e.g. after empty ones were dropped)."""
        full = rigid_body_modes(self.positions, self.frames, reference_point)
        index = {}
        for p, g in enumerate(self.grid_ids):
            for j, d in enumerate(DIRECTIONS):
                index[f"{g}.{d}"] = 6 * p + j
        try:
            rows = [index[n] for n in dof_names]
        except KeyError as exc:
            raise InputError(f"boundary geometry: DOF {exc.args[0]!r} is not a DOF of the boundary grids "
                             f"{list(self.grid_ids)}") from None
        return full[rows]

    @property
    def centroid(self) -> np.ndarray:
        return self.positions.mean(axis=0)


def _dense(matrix) -> np.ndarray:
    data = matrix.data
    arr = data.toarray() if hasattr(data, "toarray") else np.asarray(data)
    arr = np.asarray(arr, dtype=float)
    form = getattr(matrix, "form", None)
    if form == 6 and arr.shape[0] == arr.shape[1]:  # symmetric: Nastran may store one triangle
        if not np.allclose(arr, arr.T) and (np.allclose(np.tril(arr, -1), 0) or np.allclose(np.triu(arr, 1), 0)):
            arr = arr + arr.T - np.diag(np.diag(arr))
    return arr


def _card_lines(text: str, name: str) -> list[list[str]] | None:
    """The 8-character fields 2-9 of each line of the first ``name`` card and its continuations
    (small-field or free-field), or ``None`` without such a card."""
    out, active = [], False
    for line in text.splitlines():
        if line.startswith("$"):
            continue
        head = line[:8].strip().upper()
        if not active:
            if head.startswith(name):
                active = True
            else:
                continue
        elif head and not head.startswith("+"):
            break
        if "," in line:
            out.append([f.strip() for f in line.split(",")[1:]])
        else:
            body = line.rstrip("\n")[8:72]
            out.append([body[i:i + 8].strip() for i in range(0, len(body), 8)])
    return out if active else None


def _boundary_grids(text: str, where: str) -> tuple[list[tuple[int, str]], str]:
    """(grid, components) of the boundary in matrix order: from EXTRN (punch file), else from the
    SECONCT grid pairs (assembly file; all six components), and which card it was."""
    lines = _card_lines(text, "EXTRN")
    if lines is not None:
        fields = [f for row in lines for f in row if f != ""]
        if len(fields) % 2:
            raise InputError(f"{where}: the EXTRN card has an odd number of fields; expected (grid, components) pairs")
        try:
            pairs = [(int(fields[i]), fields[i + 1]) for i in range(0, len(fields), 2)]
        except ValueError:
            raise InputError(f"{where}: the EXTRN card holds a non-integer grid id; expected (grid, components) "
                             "pairs") from None
        return [(g, c) for g, c in pairs if c not in ("0", "")], "EXTRN"
    lines = _card_lines(text, "SECONCT")
    if lines is not None:
        tokens = [f for row in lines[1:] for f in row if f != ""]
        grids = []
        for k in range(0, len(tokens) - 1, 2):
            if "THRU" in (tokens[k].upper(), tokens[k + 1].upper()):
                break
            try:
                grids.append((int(tokens[k]), "123456"))
            except ValueError:
                break
        return grids, "SECONCT"
    raise InputError(f"{where}: no EXTRN or SECONCT card; expected the external superelement's boundary DOF list "
                     "(or give n_boundary)")


#: the cards pyNastran is given (positions and frames); the rest of a punch file is not needed
GEOMETRY_CARDS = ("GRID", "CORD1R", "CORD1C", "CORD1S", "CORD2R", "CORD2C", "CORD2S")


def _geometry_cards(text: str) -> list[str]:
    """The GRID and coordinate-system cards of a bulk-data text, with their continuation lines."""
    keep, out = False, []
    for line in text.splitlines():
        if line.startswith("$") or not line.strip():
            continue
        head = line[:8].split(",")[0].strip().upper().rstrip("*").strip()
        if head and not head.startswith(("+", "*")):
            keep = head in GEOMETRY_CARDS
        if keep:
            out.append(line)
    return out


#: how a boundary GRID with a blank CD field outputs its DOFs: Nastran's rule (basic) or its CP frame
BLANK_CD = ("basic", "cp")


def read_boundary_geometry(path, *, blank_cd: str = "basic") -> tuple[BoundaryGeometry, int]:
    """The boundary grids and DOF order of a Nastran punch (EXTRN) or assembly (SECONCT) file, with
    the GRID and CORD2R cards (read by pyNastran), and the number of boundary DOFs.

    ``blank_cd``: the output frame of a grid whose CD field is blank, ``"basic"`` (Nastran's
    rule) or ``"cp"`` (the frame its position is given in). The rigid-body check
    (:meth:`~impmob_uq.equipment.craig_bampton.CraigBamptonModel.rigid_body_check`) tells which
    one the matrices were written in: K_bb Phi_r is rounding only for the right one.
    """
    path = Path(path)
    where = f"Nastran punch file {path.name!r}"
    if blank_cd not in BLANK_CD:
        raise InputError(f"{where}: blank_cd {blank_cd!r}; expected one of {BLANK_CD}")
    if not path.is_file():
        raise InputError(f"{where}: not found")
    text = path.read_text(errors="replace")
    pairs, _card = _boundary_grids(text, where)
    names, grids = [], []
    for gid, comp in pairs:
        if not comp.isdigit() or any(c not in "123456" for c in comp):
            raise InputError(f"{where}: EXTRN grid {gid} components {comp!r}; expected digits 1-6")
        grids.append(gid)
        names += [f"{gid}.{DIRECTIONS[int(c) - 1]}" for c in comp]
    body = "\n".join(_geometry_cards(text))
    import tempfile

    bdf_mod = pynastran("bdf.bdf")
    with tempfile.TemporaryDirectory() as tmp:
        deck = Path(tmp) / "boundary.bdf"
        deck.write_text(body + "\n")
        with quiet():
            model = bdf_mod.BDF(debug=None)
            try:
                model.read_bdf(str(deck), punch=True, xref=True)
            except Exception as exc:  # pyNastran raises many kinds on a bad deck
                raise InputError(f"{where}: pyNastran could not read its GRID/CORD2R cards ({exc})") from None
    pos, frames = [], []
    for gid in grids:
        if gid not in model.nodes:
            raise InputError(f"{where}: EXTRN grid {gid} has no GRID card; expected the boundary grids' GRID cards")
        g = model.nodes[gid]
        pos.append(g.get_position())
        cd = g.cd if g.cd or blank_cd == "basic" else g.cp
        frames.append(np.eye(3) if not cd else np.asarray(model.coords[cd].beta(), dtype=float))
    geom = BoundaryGeometry(tuple(grids), np.asarray(pos, dtype=float), np.asarray(frames, dtype=float), tuple(names))
    return geom, len(names)


def read_craig_bampton_op4(path, *, stiffness: str = "KAA", mass: str = "MAA", n_boundary: int | None = None,
                           punch=None, drop_empty: bool = True,
                           blank_cd: str = "basic") -> tuple[CraigBamptonModel, BoundaryGeometry | None]:
    """A Craig-Bampton model from a Nastran OP4 file (module docstring).

    Parameters
    ----------
    path : OP4 file
    stiffness, mass : names of the reduced stiffness and mass matrices in the file
    n_boundary : number of boundary DOFs (the matrices' first rows), if no ``punch`` is given
    punch : the ``.pch`` or ``.asm`` file with the EXTRN card (sets the split and the DOF names)
    drop_empty : drop boundary DOFs with neither stiffness nor mass (with a note), else refuse
    blank_cd : output frame of a boundary grid with a blank CD (:func:`read_boundary_geometry`)

    Returns the model and the boundary geometry (``None`` without ``punch``).
    """
    path = Path(path)
    where = f"OP4 file {path.name!r}"
    if not path.is_file():
        raise InputError(f"{where}: not found")
    op4 = pynastran("op4.op4")
    with quiet():
        try:
            mats = op4.read_op4(str(path))
        except Exception as exc:
            raise InputError(f"{where}: pyNastran could not read it as OP4 ({exc})") from None
    missing = [n for n in (stiffness, mass) if n not in mats]
    if missing:
        raise InputError(f"{where}: no matrix named {missing}; the file holds {sorted(mats)}; expected the reduced "
                         "stiffness and mass (give their names: stiffness_matrix, mass_matrix)")
    k, m = _dense(mats[stiffness]), _dense(mats[mass])
    geom, names = None, None
    if punch is not None:
        geom, nb = read_boundary_geometry(punch, blank_cd=blank_cd)
        if n_boundary is not None and int(n_boundary) != nb:
            raise InputError(f"{where}: n_boundary = {n_boundary} but the punch file's EXTRN lists {nb} boundary DOFs; "
                             "expected them to agree (or give one of the two)")
        names = geom.dof_names
        n_boundary = nb
    if n_boundary is None:
        raise InputError(f"{where}: the boundary/modal split is unknown; give n_boundary or the punch file (.pch/.asm "
                         "with the EXTRN card)")
    model = CraigBamptonModel.from_matrices(k, m, int(n_boundary), names, drop_empty=drop_empty,
                                            source=f"{path.name} ({stiffness}, {mass})")
    return model, geom


def read_craig_bampton_npz(path, *, drop_empty: bool = True) -> CraigBamptonModel:
    """A Craig-Bampton model from an NPZ file (arrays named in the module docstring)."""
    path = Path(path)
    where = f"NPZ file {path.name!r}"
    if not path.is_file():
        raise InputError(f"{where}: not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in z.files}
    except (ValueError, OSError) as exc:
        raise InputError(f"{where}: does not read as NPZ ({exc})") from None
    dofs = data.get("boundary_dofs")
    dofs = None if dofs is None else tuple(str(x) for x in dofs)
    if {"stiffness", "mass", "n_boundary"} <= set(data):
        return CraigBamptonModel.from_matrices(data["stiffness"], data["mass"], int(data["n_boundary"]), dofs,
                                               drop_empty=drop_empty, source=path.name)
    # aliases: the participation factors L = M_qb (n_q, b) for M_bq, K_qq = diag(omega_q^2) for the frequencies
    if "coupling_mass" not in data and "participation" in data:
        data["coupling_mass"] = np.asarray(data.pop("participation"), dtype=float).T
    if "modal_frequency_hz" not in data and "modal_stiffness" in data:
        kq = np.asarray(data.pop("modal_stiffness"), dtype=float)
        kq = np.diag(kq) if kq.ndim == 2 else kq
        if np.any(kq <= 0):
            raise InputError(f"{where}: modal_stiffness holds values <= 0; expected omega_q^2 > 0 [rad^2/s^2]")
        data["modal_frequency_hz"] = np.sqrt(kq) / (2 * np.pi)
    need = ("boundary_mass", "coupling_mass", "modal_frequency_hz")
    missing = [k for k in need if k not in data]
    if missing:
        raise InputError(f"{where}: lacks array(s) {missing}; holds {sorted(data)}; expected {list(need)} (or "
                         "participation for coupling_mass, modal_stiffness for modal_frequency_hz; optionally "
                         "boundary_stiffness, boundary_dofs), or stiffness, mass and n_boundary")
    mbb = data["boundary_mass"]
    if dofs is None:
        dofs = tuple(f"b{i + 1}" for i in range(np.shape(mbb)[0]))
    return CraigBamptonModel(dofs, mbb, data["coupling_mass"], data["modal_frequency_hz"],
                             data.get("boundary_stiffness"), path.name)


def _labelled_matrix(path, where):
    import pandas as pd

    try:
        df = pd.read_csv(path, comment="#", skipinitialspace=True)
    except FileNotFoundError:
        raise InputError(f"{where}: not found") from None
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as exc:
        raise InputError(f"{where}: does not read as CSV ({exc})") from None
    df.columns = [str(c).strip() for c in df.columns]
    if not df.columns.size or df.columns[0] != "dof":
        raise InputError(f"{where}: first column {df.columns[0] if df.columns.size else None!r}; expected 'dof' (the "
                         "row names) then one column per DOF")
    rows = [str(x).strip() for x in df["dof"]]
    cols = list(df.columns[1:])
    if rows != cols:
        raise InputError(f"{where}: row names {rows[:4]}... differ from the column names {cols[:4]}...; expected a "
                         "square matrix with the same DOF order both ways")
    try:
        a = df[cols].apply(pd.to_numeric, errors="raise").to_numpy(dtype=float)
    except (ValueError, TypeError):
        raise InputError(f"{where}: holds non-numeric cells; expected numbers") from None
    return rows, a


def read_craig_bampton_csv(mass_path, stiffness_path, *, drop_empty: bool = True) -> CraigBamptonModel:
    """A Craig-Bampton model from two labelled CSV matrices (module docstring)."""
    rows_m, m = _labelled_matrix(mass_path, f"CSV mass file {Path(mass_path).name!r}")
    rows_k, k = _labelled_matrix(stiffness_path, f"CSV stiffness file {Path(stiffness_path).name!r}")
    if rows_m != rows_k:
        raise InputError(f"CSV files {Path(mass_path).name!r} and {Path(stiffness_path).name!r}: different DOF names; "
                         "expected the same DOFs in the same order")
    modal = [i for i, r in enumerate(rows_m) if r.lower().startswith("q") and r[1:].isdigit()]
    nb = len(rows_m) - len(modal)
    if not modal or modal != list(range(nb, len(rows_m))):
        raise InputError(f"CSV file {Path(mass_path).name!r}: the modal coordinates (q1, q2, ...) must follow the "
                         "boundary DOFs; expected boundary DOFs first, then q1..qn")
    return CraigBamptonModel.from_matrices(k, m, nb, rows_m[:nb], drop_empty=drop_empty,
                                           source=f"{Path(mass_path).name}, {Path(stiffness_path).name}")
