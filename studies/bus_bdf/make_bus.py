"""Write ``bus.bdf``: a small spacecraft bus as a Nastran deck (mm-N-t), the source of the
bus_bdf study. Run ``python studies/bus_bdf/make_bus.py`` to regenerate it (deterministic).

The structure (all numbers are assumptions of a generic small bus, no real spacecraft):

* a box 1000 x 1000 mm (x, y) and 1200 mm high (z), the launcher interface at z = 0;
* four side panels and a top panel: honeycomb sandwich as equivalent shells (PSHELL 12 mm,
  E = 15 GPa, 100 kg/m^3, with 2.5 kg/m^2 NSM for skins, inserts and harness), CQUAD4 on a
  125 x 120 mm grid (side panels) and 125 x 125 mm (top), with CTRIA3 in the top panel's corners;
* a base ring of 32 aluminium CBARs (PBARL BOX 60 x 60 x 4 mm) along the bottom edge, held
  (SPC 123456) at eight bolt points: the four corners and the mid-sides;
* eight equipment boxes as CONM2 (mass, CG offset from the mounting point, inertia) on the
  inside of the panels, each on a mounting grid tied to the four panel grids around it by an
  RBE2 (stiff bracket) or an RBE3 (load-spreading insert pattern).
"""

from __future__ import annotations

from pathlib import Path

HERE = Path(__file__).resolve().parent

NX, NY, NZ = 8, 8, 10  # divisions along x, y (both 1000 mm) and z (1200 mm)
AX, AY, H = 1000.0, 1000.0, 1200.0

# name, panel, (u, v) grid indices of the lower-left of the 2 x 2-cell footprint, rigid element,
# mass [t], CG offset from the mounting grid [mm], inertia about the CG (I11, I21, I22, I31, I32, I33) [t mm^2]
BOXES = [
    ("OBC", "+x", (2, 3), "RBE2", 12e-3, (-80.0, 0.0, 10.0), (60.0, 0.0, 45.0, 0.0, 0.0, 50.0)),
    ("PCDU", "+x", (5, 7), "RBE3", 6e-3, (-60.0, 5.0, 0.0), (20.0, 0.0, 18.0, 0.0, 0.0, 15.0)),
    ("BAT", "-x", (3, 4), "RBE2", 15e-3, (70.0, 0.0, -10.0), (80.0, 2.0, 70.0, 0.0, 1.0, 60.0)),
    ("XPDR", "+y", (4, 2), "RBE3", 8e-3, (0.0, -50.0, 0.0), (25.0, 0.0, 30.0, 0.0, 0.0, 22.0)),
    ("RW", "-y", (2, 6), "RBE2", 10e-3, (0.0, 90.0, 0.0), (40.0, 0.0, 55.0, 0.0, 0.0, 40.0)),
    ("STR", "top", (1, 1), "RBE2", 5e-3, (0.0, 0.0, -60.0), (12.0, 0.0, 12.0, 0.0, 0.0, 9.0)),
    ("GYRO", "top", (5, 3), "RBE3", 9e-3, (10.0, 0.0, -70.0), (30.0, 0.0, 28.0, 0.0, 0.0, 25.0)),
    ("MTQ", "top", (2, 5), "RBE2", 7e-3, (0.0, -10.0, -50.0), (18.0, 0.0, 20.0, 0.0, 0.0, 16.0)),
]


def _f(x: float) -> str:
    """A number in 8 characters of a small-field Nastran card."""
    s = f"{x:.6g}"
    if "e" in s or "E" in s:
        m, e = s.lower().split("e")
        s = f"{float(m):.3g}{int(e):+d}"
    elif "." not in s:
        s += "."
    if len(s) > 8:
        raise ValueError(f"{x!r} does not fit in 8 characters")
    return s


_CONT = [0]


def _card(name, *fields) -> str:
    """Free-field card, eight data fields per line (continuations added)."""
    txt = ["" if f is None else (_f(f) if isinstance(f, float) else str(f)) for f in fields]
    rows = [txt[k:k + 8] for k in range(0, len(txt), 8)] or [[]]
    out = []
    mark = ""
    for k, row in enumerate(rows):
        head = name if k == 0 else mark
        if k < len(rows) - 1:
            _CONT[0] += 1
            mark = f"+C{_CONT[0]}"
            row = row + [""] * (8 - len(row)) + [mark]
        out.append(",".join([head] + row))
    return "\n".join(out)


def build() -> tuple[str, dict]:
    nid: dict[tuple, int] = {}
    lines = []

    def grid(x, y, z) -> int:
        key = (round(x, 6), round(y, 6), round(z, 6))
        if key not in nid:
            nid[key] = len(nid) + 1
            lines.append(_card("GRID", nid[key], None, float(x), float(y), float(z)))
        return nid[key]

    # perimeter stations (counter-clockwise from the origin), 32 per level
    per = []
    for i in range(NX):
        per.append((i * AX / NX, 0.0))
    for j in range(NY):
        per.append((AX, j * AY / NY))
    for i in range(NX, 0, -1):
        per.append((i * AX / NX, AY))
    for j in range(NY, 0, -1):
        per.append((0.0, j * AY / NY))
    side = [[grid(x, y, k * H / NZ) for (x, y) in per] for k in range(NZ + 1)]
    top = [[grid(i * AX / NX, j * AY / NY, H) for i in range(NX + 1)] for j in range(NY + 1)]

    eid = 1
    elems = []
    for k in range(NZ):
        for s in range(len(per)):
            a, b = side[k][s], side[k][(s + 1) % len(per)]
            c, d = side[k + 1][(s + 1) % len(per)], side[k + 1][s]
            elems.append(_card("CQUAD4", eid, 1, a, b, c, d))
            eid += 1
    corners = {(0, 0), (NX - 1, 0), (0, NY - 1), (NX - 1, NY - 1)}
    for j in range(NY):
        for i in range(NX):
            a, b, c, d = top[j][i], top[j][i + 1], top[j + 1][i + 1], top[j + 1][i]
            if (i, j) in corners:
                elems.append(_card("CTRIA3", eid, 1, a, b, c))
                elems.append(_card("CTRIA3", eid + 1, 1, a, c, d))
                eid += 2
            else:
                elems.append(_card("CQUAD4", eid, 1, a, b, c, d))
                eid += 1
    ring = []
    for s in range(len(per)):
        a, b = side[0][s], side[0][(s + 1) % len(per)]
        ring.append(_card("CBAR", 1000 + s, 2, a, b, 0.0, 0.0, 1.0))
    bolts = [side[0][s] for s in range(0, len(per), NX // 2)]

    # equipment boxes
    def panel_grid(panel, u, v):
        if panel == "top":
            return top[v][u]
        offset = {"-y": 0, "+x": NX, "+y": 2 * NX, "-x": 3 * NX}[panel]
        return side[v][offset + u]

    def inward(panel):
        return {"+x": (-1, 0, 0), "-x": (1, 0, 0), "+y": (0, -1, 0), "-y": (0, 1, 0), "top": (0, 0, -1)}[panel]

    import numpy as np

    coords = {v: np.array(k) for k, v in nid.items()}
    rigid, masses, mounts = [], [], {}
    next_grid = max(nid.values()) + 1
    for b, (name, panel, (u, v), kind, m, off, inertia) in enumerate(BOXES):
        feet = [panel_grid(panel, u + du, v + dv) for du, dv in ((0, 0), (2, 0), (2, 2), (0, 2))]
        centre = np.mean([coords[g] for g in feet], axis=0) + 30.0 * np.array(inward(panel))
        g = next_grid
        next_grid += 1
        lines.append(_card("GRID", g, None, *(float(c) for c in centre)))
        mounts[name] = g
        if kind == "RBE2":
            rigid.append(_card("RBE2", 5001 + b, g, 123456, *feet))
        else:
            rigid.append(_card("RBE3", 5001 + b, None, g, 123456, 1.0, 123, *feet))
        masses.append(f"$ {name}: {m * 1e3:g} kg")
        masses.append(_card("CONM2", 6001 + b, g, 0, float(m), *(float(o) for o in off), None,
                            *(float(i) for i in inertia)))

    head = [
        "$ bus.bdf: generic small spacecraft bus for impmob_uq (studies/bus_bdf/make_bus.py writes it)",
        "$ provenance: assumption: generic small bus invented for the bus_bdf study, no real spacecraft",
        "$ units mm-N-t (mm, N, tonne, s); launcher interface: the eight bolt grids of the base ring",
        "SOL 103", "CEND", "TITLE = generic bus, base held at the bolts", "SPC = 1", "METHOD = 1",
        "DISP(PLOT) = ALL", "SPCFORCES(PLOT) = ALL", "MEFFMASS(PLOT,PARTFAC) = YES", "BEGIN BULK",
        "PARAM,POST,-1", "PARAM,GRDPNT,0", "EIGRL,1,,600.", "$ sandwich side and top panels (equivalent shell)",
        _card("PSHELL", 1, 1, 12.0, 1, None, None, None, 2.5e-9),
        _card("MAT1", 1, 15000.0, None, 0.3, 1.0e-10),
        "$ base ring: aluminium box section 60 x 60 x 4 mm",
        _card("PBARL", 2, 2, None, "BOX", None, None, None, None, 60.0, 60.0, 4.0, 4.0),
        _card("MAT1", 2, 70000.0, None, 0.33, 2.7e-9),
        _card("SPC1", 1, 123456, *bolts),
    ]
    text = "\n".join(head + lines + elems + ring + rigid + masses + ["ENDDATA"]) + "\n"
    return text, mounts


def main() -> None:
    text, mounts = build()
    (HERE / "bus.bdf").write_text(text)
    print(f"wrote {HERE / 'bus.bdf'}; box mounting grids: {mounts}")


if __name__ == "__main__":
    main()
