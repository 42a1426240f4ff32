"""Coupled CalculiX reference for a unit on four feet: a rigid box with internal spring-masses.

Issue #11, oracle 4: a unit whose base is a rigid box bolted to the panel at its feet, against
the impedance/mobility solve of the same unit as an
:class:`~impmob_uq.equipment.effective_mass.EffectiveMassUnit` on feet (the rigid-body
transformation ties the feet's out-of-plane DOFs to the box's z, rx, ry about its reference point).

How the box is modelled in CalculiX (:func:`feet_deck`):

* The box is a ``*RIGID BODY`` (``REF NODE`` at the reference point O in the panel plane, a
  ``ROT NODE`` whose translations are the box's rotations) over its own nodes: one foot node per
  foot (at the foot's position), the nodes of its point masses and the attachment nodes of its
  internal oscillators. Its x, y and rz are held (``*BOUNDARY`` on the reference node's DOFs 1, 2
  and the rotation node's DOF 3): the panel model moves out of plane only (its in-plane DOFs are
  held everywhere), and the impedance/mobility unit holds the DOFs it is not attached by at rest.
* Each foot of the box is tied to the panel node under it along z only, by a SPRING2 (DOF 3 to
  DOF 3) of ``foot_stiffness_n_m`` (1e12 N/m, four to six orders stiffer than the panel at the feet: a
  pinned, out-of-plane-only foot as the unit's ``Foot(dofs=("z",))``), and the foot force is the
  spring force (``*NODE PRINT RF`` at the box's foot node). ``foot_tie="rigid_body"`` puts the
  panel's foot nodes into the ``*RIGID BODY`` instead (their in-plane ``*BOUNDARY`` taken off:
  CalculiX refuses a DOF held by an SPC and dependent in an MPC): the box's motion agrees with the
  spring tie to 1e-4 rms (measured on the test's box), but there is no foot force to read.
* What RF is in a modal steady-state run: the spring force of the superposed modes. With the
  panel's structural damping (element-wise, not on the springs) the truncated modal basis leaves
  out the panel damping's share of the force at a stiff connection: the FE foot force comes out
  about ``F / (1 + j eta)`` (a phase error of about eta = 0.04 rad, 3.5 % complex rms), while its
  magnitude, and so its rms, is right to O(eta^2) (with coupled modes to 6x the top frequency:
  within 0.06 % of impedance/mobility, and within 0.08 % on the resultant z, rx, ry against the
  box's own inertia ``T^T F = M~ q`` on the FE's motion).
  Compare rms values, not complex FRFs, of the foot forces.
* The rigid box's mass, centre of gravity and inertia are six equal point masses (``MASS``
  elements) at CG +- a_x e_x, +- a_y e_y, +- a_z e_z (:func:`equivalent_point_masses`; CalculiX
  2.20 has no ``*ROTARY INERTIA``): the same mass, first and second moments as the box
  (principal axes along x, y, z).
* Each internal mode is a spring-mass-dashpot along z (SPRING2 + MASS + DASHPOTA, as
  :mod:`impmob_uq.fe.attachments`) from a node of the box (the reference node or an attachment
  node at the oscillator's position in the plane of the feet) to its mass node.
* Every panel interface node carries the 1e-3 N/m connection SPRING1 (same node tie-in as the
  carrier run, :mod:`impmob_uq.fe.attachments`).

The load is the base acceleration in the relative formulation (:mod:`impmob_uq.fe.reference`):
GRAV on the panel elements and a ``*CLOAD`` of -m on every MASS node (the box's point masses
included: CalculiX carries loads on a rigid body's nodes to its reference node). Outputs per unit
base acceleration: the box's reference acceleration (z: 1 - omega^2 u; rx, ry: -omega^2 theta),
the four foot forces (carrier on unit, the solver's ``force`` sign) and the absolute acceleration
of every interface node.

The matching unit (:meth:`BoxOnFeet.unit`): its rigid mass is the box's mass matrix about O plus
the oscillator masses as points in the plane of the feet; mode n has the participation
``sqrt(m_n) T_P[z]`` (the z row of the rigid-body transformation at its position P), so the
residual mass is the box's own. :meth:`BoxOnFeet.single_point_unit` is the paper's single-point
model of the same box: all its mass at one node, the modes' z effective masses as oscillators.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..equipment.effective_mass import EffectiveMassUnit, Foot, effective_mass_unit
from ..equipment.rigid import RigidBody, point_transformation, rigid_mass_matrix
from ..errors import FEError, InputError
from ..model import EquipmentUnit
from .attachments import interface_spring_lines
from .calculix import parse_dat, run_ccx
from .carrier import _nev_guess, interface_nodes
from .panel import PANEL_ELSET, PanelMesh, SandwichPanel, n_elements, panel_deck_lines

__all__ = [
    "BoxOnFeet",
    "BoxOscillator",
    "FeetFEResult",
    "FeetValidation",
    "coupled_feet_frf_calculix",
    "equivalent_point_masses",
    "feet_deck",
    "feet_validation",
    "impmob_feet_frf",
]

#: stiffness of the z-only foot spring between the panel node and the box's foot node [N/m]
FOOT_STIFFNESS = 1.0e12
#: height of an oscillator's mass node above its attachment node (the dashpot acts along z) [m]
OSCILLATOR_OFFSET = 0.05
#: the box's reference DOFs (what a plate carrier can move it in)
BOX_DOFS = ("z", "rx", "ry")


@dataclass(frozen=True)
class BoxOscillator:
    """One internal mode of the box: a spring-mass-dashpot along z at ``position_m`` (x, y) [m]
    of the box's base (panel coordinates).

    Parameters
    ----------
    name : str
    frequency_hz : float [Hz]  fixed-base natural frequency
    mass_kg : float [kg]  oscillator mass (its z effective mass)
    damping_ratio : float [-]  viscous, Q = 1 / (2 xi)
    position_m : (x, y) [m]
    """

    name: str
    frequency_hz: float
    mass_kg: float
    damping_ratio: float
    position_m: tuple

    def __post_init__(self):
        for k in ("frequency_hz", "mass_kg"):
            v = getattr(self, k)
            if isinstance(v, bool) or not np.isfinite(v) or v <= 0:
                raise InputError(f"oscillator {self.name!r}.{k}: {v!r}; expected a finite value > 0")
        if not np.isfinite(self.damping_ratio) or self.damping_ratio < 0:
            raise InputError(f"oscillator {self.name!r}.damping_ratio: {self.damping_ratio!r}; expected >= 0")
        p = np.asarray(self.position_m, dtype=float)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise InputError(f"oscillator {self.name!r}.position_m: {self.position_m!r}; expected (x, y) in m")
        object.__setattr__(self, "position_m", (float(p[0]), float(p[1])))

    @property
    def stiffness_n_m(self) -> float:
        return self.mass_kg * (2 * np.pi * self.frequency_hz) ** 2

    @property
    def damping_n_s_m(self) -> float:
        return 2 * self.damping_ratio * self.mass_kg * 2 * np.pi * self.frequency_hz


@dataclass(frozen=True)
class BoxOnFeet:
    """A rigid box on feet with internal oscillators, on a panel (coordinates of the panel, z up).

    Parameters
    ----------
    name : str
        Unit name; the feet's carrier DOFs are ``"<name>.<foot>.z"``, the box's reference DOFs
        ``"<name>.z"``, ``"<name>.rx"``, ``"<name>.ry"``.
    reference_m : (x, y) [m]
        The reference point O (in the panel plane, z = 0): the rigid body's reference node.
    feet : mapping ``{foot name: (x, y)}`` [m]
        Foot positions; each must be a panel mesh node.
    body : RigidBody
        The box without its oscillator masses: mass, CG (x, y, z) [m] and inertia about the CG
        (principal axes along x, y, z: off-diagonal terms are refused, see
        :func:`equivalent_point_masses`).
    oscillators : sequence of BoxOscillator
    """

    name: str
    reference_m: tuple
    feet: Mapping[str, tuple]
    body: RigidBody
    oscillators: Sequence[BoxOscillator] = ()

    def __post_init__(self):
        ref = np.asarray(self.reference_m, dtype=float)
        if ref.shape != (2,) or not np.all(np.isfinite(ref)):
            raise InputError(f"box {self.name!r}.reference_m: {self.reference_m!r}; expected (x, y) in m")
        object.__setattr__(self, "reference_m", (float(ref[0]), float(ref[1])))
        if len(self.feet) < 3:
            raise InputError(f"box {self.name!r}.feet: {len(self.feet)} feet; expected at least 3 (not in one line) "
                             "to carry z, rx, ry")
        object.__setattr__(self, "feet", {str(k): (float(v[0]), float(v[1])) for k, v in self.feet.items()})
        object.__setattr__(self, "oscillators", tuple(self.oscillators))
        equivalent_point_masses(self.body)  # checks the inertia

    @property
    def reference_xyz(self) -> np.ndarray:
        return np.array([self.reference_m[0], self.reference_m[1], 0.0])

    @property
    def total_mass_kg(self) -> float:
        return float(self.body.mass_kg + sum(o.mass_kg for o in self.oscillators))

    def foot_labels(self) -> list[str]:
        return [f"{self.name}.{f}.z" for f in self.feet]

    def foot_points(self) -> dict[str, tuple[float, float]]:
        """``{"<name>.<foot>.z": (x, y)}``: the carrier interface points of the feet."""
        return {f"{self.name}.{f}.z": xy for f, xy in self.feet.items()}

    def rigid_mass_matrix(self) -> np.ndarray:
        """6 x 6 rigid mass about O: the box's plus the oscillator masses as points at z = 0."""
        o = self.reference_xyz
        m6 = self.body.mass_matrix(o)
        for osc in self.oscillators:
            m6 = m6 + rigid_mass_matrix(osc.mass_kg, [*osc.position_m, 0.0], np.zeros((3, 3)), o)
        return m6

    def participation(self) -> np.ndarray:
        """(n, 6) L_n = sqrt(m_n) T_P[z] about O (z motion of the oscillator's attachment point)."""
        rows = [math.sqrt(osc.mass_kg) * point_transformation([*osc.position_m, 0.0], self.reference_xyz)[2]
                for osc in self.oscillators]
        return np.array(rows, dtype=float).reshape(-1, 6)

    def unit(self) -> EffectiveMassUnit:
        """The box as an effective-mass unit on its feet (z), unit DOFs z, rx, ry about O."""
        feet = [Foot(f, (x, y, 0.0), ("z",)) for f, (x, y) in self.feet.items()]
        return effective_mass_unit(
            self.name, [o.frequency_hz for o in self.oscillators], self.participation(),
            damping_ratio=[o.damping_ratio for o in self.oscillators], rigid_mass_matrix=self.rigid_mass_matrix(),
            reference_m=self.reference_xyz, dofs=BOX_DOFS, feet=feet,
            mode_labels=[o.name for o in self.oscillators])

    def single_point_unit(self, point: str | None = None) -> EquipmentUnit:
        """The paper's single-point model of the box: all its mass on ``"<point>.z"`` (default the
        unit name), its modes as parallel oscillators with their z effective masses."""
        return EquipmentUnit.from_modes(self.name, f"{point or self.name}.z",
                                        [(o.frequency_hz, o.mass_kg, o.damping_ratio) for o in self.oscillators],
                                        total_mass_kg=self.total_mass_kg)


def equivalent_point_masses(body: RigidBody) -> list[tuple[np.ndarray, float]]:
    """Six equal point masses with the body's mass, CG and inertia: m/6 at CG +- a_i e_i with
    ``a_x^2 = 3 (J_yy + J_zz - J_xx) / (2 m)`` (and cyclic), since a pair at +- a along x adds
    ``m a^2 / 3`` to J_yy and J_zz. Needs principal axes along x, y, z."""
    j = np.asarray(body.inertia_kg_m2, dtype=float)
    scale = float(np.max(np.abs(j)))
    if np.max(np.abs(j - np.diag(np.diag(j)))) > 1e-12 * scale:
        raise InputError(f"body.inertia_kg_m2: {j.tolist()}; expected a diagonal inertia tensor (principal axes "
                         "along x, y, z) for the point-mass model of the box")
    jx, jy, jz = np.diag(j)
    m = float(body.mass_kg)
    a2 = 1.5 / m * np.array([jy + jz - jx, jx + jz - jy, jx + jy - jz])
    a = np.sqrt(np.maximum(a2, 0.0))
    cg = np.asarray(body.cg_m, dtype=float)
    out = []
    for i in range(3):
        for s in (1.0, -1.0):
            p = cg.copy()
            p[i] += s * a[i]
            out.append((p, m / 6))
    return out


@dataclass(frozen=True)
class FeetFEResult:
    """Coupled CalculiX response of the panel with a box on feet, per unit base acceleration.

    Attributes
    ----------
    f_hz : (n_freq,) [Hz]  CalculiX's steady-state grid (duplicates removed)
    ref_accel : (n_freq, 3) complex  box reference acceleration z [-], rx, ry [(rad/s^2)/(m/s^2)]
    foot_force : (n_freq, n_feet) complex [N/(m/s^2)] or None  carrier on unit, along z (None
        with ``foot_tie="rigid_body"``)
    interface_accel : (n_freq, n_points) complex [-]  absolute acceleration of the interface nodes
    foot_labels, point_labels : tuple of str
    coupled_frequency_hz : (n_modes,) [Hz]
    cpu_s, wall_s : float [s]
    nev : int
    """

    f_hz: np.ndarray
    ref_accel: np.ndarray
    foot_force: np.ndarray
    interface_accel: np.ndarray
    foot_labels: tuple
    point_labels: tuple
    coupled_frequency_hz: np.ndarray
    cpu_s: float
    wall_s: float
    nev: int
    nodes: dict = field(default_factory=dict)


#: how the feet are tied to the panel (:func:`feet_deck`)
FOOT_TIES = ("spring", "rigid_body")


def feet_deck(panel: SandwichPanel, nodes: Mapping[str, int], box: BoxOnFeet, f_min_hz: float, f_max_hz: float,
              modes_max_hz: float, nev: int, points_per_interval: int = 20, bias: float = 3.0,
              foot_stiffness_n_m: float = FOOT_STIFFNESS, foot_tie: str = "spring") -> tuple[str, dict]:
    """Input deck of the coupled run (module docstring) and the node numbers it uses
    (``{"ref": R, "rot": Q, "feet": {label: box foot node}}``).

    ``foot_tie = "rigid_body"``: no foot springs; the panel's foot nodes themselves are nodes of the
    ``*RIGID BODY`` (their in-plane DOFs then follow the box, whose x, y, rz are held, instead of
    the panel's in-plane ``*BOUNDARY``). Same box motion, but no foot forces (``"feet"`` is empty).
    """
    if foot_tie not in FOOT_TIES:
        raise InputError(f"foot_tie: {foot_tie!r}; expected one of {FOOT_TIES}")
    ids, _xyz = PanelMesh(panel).nodes()
    ne = n_elements(panel)
    lines = panel_deck_lines(panel)
    foot_panel = [nodes[label] for label in box.foot_points()]
    if foot_tie == "rigid_body":
        try:
            k = lines.index("NPANEL, 1, 2")
        except ValueError:
            raise FEError("panel deck: no 'NPANEL, 1, 2' in-plane boundary line to take the feet out of") from None
        lines[k] = "NPANELF, 1, 2"
        keep = [str(int(n)) + "," for n in ids if int(n) not in foot_panel]
        b = max(i for i in range(k) if lines[i] == "*BOUNDARY")
        lines[b:b] = ["*NSET, NSET=NPANELF"] + keep
    lines += interface_spring_lines(nodes, first_element=ne + 1)
    el = ne + len(nodes) + 1
    nd = int(ids.max()) + 1
    ref, rot = nd, nd + 1
    nd += 2
    x0, y0 = box.reference_m
    lines += [f"** impmob_uq.fe.reference_feet: rigid box {box.name!r} on {len(box.feet)} feet",
              "*NODE", f"{ref}, {x0:.9g}, {y0:.9g}, 0.", f"{rot}, {x0:.9g}, {y0:.9g}, 0."]
    box_nodes = []
    foot_nodes = {}
    if foot_tie == "spring":
        spring = []
        for label, (x, y) in box.foot_points().items():
            lines += ["*NODE", f"{nd}, {x:.9g}, {y:.9g}, 0."]
            spring.append(f"{el}, {nodes[label]}, {nd}")
            foot_nodes[label] = nd
            box_nodes.append(nd)
            el += 1
            nd += 1
        lines += ["** feet: z-only springs from the panel node to the box's foot node",
                  "*ELEMENT, TYPE=SPRING2, ELSET=EFOOT"] + spring
        lines += ["*SPRING, ELSET=EFOOT", "3, 3", f"{float(foot_stiffness_n_m):.9E}"]
    else:
        box_nodes += foot_panel
    loaded = []
    masses = equivalent_point_masses(box.body)
    lines.append("** the box's mass, CG and inertia as six point masses on the rigid body")
    mass_el = []
    for p, m in masses:
        lines += ["*NODE", f"{nd}, {p[0]:.12g}, {p[1]:.12g}, {p[2]:.12g}"]
        mass_el.append(f"{el}, {nd}")
        box_nodes.append(nd)
        loaded.append((nd, m))
        el += 1
        nd += 1
    lines += ["*ELEMENT, TYPE=MASS, ELSET=EBOXM"] + mass_el + ["*MASS, ELSET=EBOXM", f"{masses[0][1]:.12g}"]
    osc_nodes = []
    for k, o in enumerate(box.oscillators):
        px, py = o.position_m
        if abs(px - x0) < 1e-12 and abs(py - y0) < 1e-12:
            base = ref
        else:
            base = nd
            lines += ["*NODE", f"{base}, {px:.12g}, {py:.12g}, 0."]
            box_nodes.append(base)
            nd += 1
        lines += [f"** {o.name}: f={o.frequency_hz:.9g} Hz, m={o.mass_kg:.9g} kg, xi={o.damping_ratio:.9g}",
                  "*NODE", f"{nd}, {px:.12g}, {py:.12g}, {OSCILLATOR_OFFSET:.9g}",
                  f"*ELEMENT, TYPE=SPRING2, ELSET=EBK{k + 1}", f"{el}, {base}, {nd}",
                  f"*SPRING, ELSET=EBK{k + 1}", "3, 3", f"{o.stiffness_n_m:.12g}",
                  f"*ELEMENT, TYPE=MASS, ELSET=EBM{k + 1}", f"{el + 1}, {nd}",
                  f"*MASS, ELSET=EBM{k + 1}", f"{o.mass_kg:.12g}"]
        if o.damping_ratio > 0:
            lines += [f"*ELEMENT, TYPE=DASHPOTA, ELSET=EBC{k + 1}", f"{el + 2}, {base}, {nd}",
                      f"*DASHPOT, ELSET=EBC{k + 1}", "", f"{o.damping_n_s_m:.12g}"]
        loaded.append((nd, o.mass_kg))
        osc_nodes.append(nd)
        el += 3
        nd += 1
    lines += ["*NSET, NSET=NBOX"] + [f"{n}," for n in box_nodes]
    lines += [f"*RIGID BODY, NSET=NBOX, REF NODE={ref}, ROT NODE={rot}"]
    if foot_nodes:
        lines += ["*NSET, NSET=NBOXFEET"] + [f"{n}," for n in foot_nodes.values()]
    lines += ["*NSET, NSET=NOUT"] + [f"{n}," for n in list(nodes.values()) + [ref, rot]]
    lines += ["** the box's x, y, rz held (the panel moves out of plane only)", "*BOUNDARY",
              f"{ref}, 1, 2", f"{rot}, 3, 3"]
    if osc_nodes:
        lines += ["*NSET, NSET=NBOSC"] + [f"{n}," for n in osc_nodes] + ["*BOUNDARY", "NBOSC, 1, 2"]
    lines += ["*STEP", "*FREQUENCY, STORAGE=YES", f"{int(nev)}, 0., {float(modes_max_hz):.9g}", "*END STEP"]
    lines += ["*STEP", "*STEADY STATE DYNAMICS",
              f"{float(f_min_hz):.9g}, {float(f_max_hz):.9g}, {int(points_per_interval)}, {float(bias):.9g}",
              "*DLOAD", f"{PANEL_ELSET}, GRAV, 1., 0., 0., -1.", "*CLOAD"]
    lines += [f"{n}, 3, {-m:.12g}" for n, m in loaded]
    lines += ["*NODE PRINT, NSET=NOUT", "U"]
    if foot_nodes:
        lines += ["*NODE PRINT, NSET=NBOXFEET", "RF"]
    lines.append("*END STEP")
    return "\n".join(lines) + "\n", {"ref": ref, "rot": rot, "feet": foot_nodes}


_RE_SSD_HEAD = re.compile(r"P A R T I C I P A T I O N\s+F A C T O R S\s+F O R\s+F R E Q U E N C Y")
_RE_FORCES = re.compile(r"^\s*forces \(fx,fy,fz\) for set (\S+) and time\s+(\S+)")


def _ssd_force_blocks(dat_text: str) -> list[dict]:
    """Per steady-state frequency, ``{node: complex (fx, fy, fz)}`` from the two ``forces`` blocks
    (real, then imaginary) that follow its header."""
    lines = dat_text.splitlines()
    out, cur = [], None
    i = 0
    while i < len(lines):
        if _RE_SSD_HEAD.search(lines[i]):
            if cur is not None:
                out.append(cur)
            cur = []
        elif _RE_FORCES.match(lines[i]) and cur is not None:
            block, j = {}, i + 1
            while j < len(lines) and not lines[j].strip():
                j += 1
            while j < len(lines):
                parts = lines[j].split()
                if len(parts) != 4 or not parts[0].isdigit():
                    break
                try:
                    block[int(parts[0])] = np.array([float(p.replace("D", "E")) for p in parts[1:]])
                except ValueError:
                    raise FEError(f".dat parse error at line {j + 1}: {lines[j]!r}") from None
                j += 1
            cur.append(block)
            i = j
            continue
        i += 1
    if cur is not None:
        out.append(cur)
    res = []
    for k, blocks in enumerate(out):
        if len(blocks) != 2 or set(blocks[0]) != set(blocks[1]):
            raise FEError(f".dat parse error: steady-state frequency {k + 1} has {len(blocks)} force blocks; expected "
                          "a real and an imaginary block over the same nodes")
        res.append({n: blocks[0][n] + 1j * blocks[1][n] for n in blocks[0]})
    return res


def coupled_feet_frf_calculix(panel: SandwichPanel, box: BoxOnFeet, f_min_hz: float, f_max_hz: float, *,
                              extra_points: Mapping[str, tuple[float, float]] | None = None,
                              modes_max_hz: float | None = None, points_per_interval: int = 20, bias: float = 3.0,
                              foot_stiffness_n_m: float = FOOT_STIFFNESS, foot_tie: str = "spring",
                              timeout_s: float = 1800.0, executable: str | None = None,
                              nev: int | None = None) -> FeetFEResult:
    """The panel with the box on its feet under unit base acceleration along z, by CalculiX.

    Parameters
    ----------
    panel : SandwichPanel
    box : BoxOnFeet
    f_min_hz, f_max_hz : float [Hz]  steady-state band
    extra_points : mapping ``{dof_label: (x, y)}``, optional
        More interface nodes (with the connection spring, as in the carrier run), e.g. the point
        of the single-point model, so both coupled runs and the carrier have the same nodes.
    modes_max_hz : float [Hz], optional  coupled modes superposed; default 3 x ``f_max_hz``
    foot_stiffness_n_m : float [N/m]  the z-only foot springs
    foot_tie : {"spring", "rigid_body"}
        ``"rigid_body"``: the panel's foot nodes in the box's ``*RIGID BODY`` (no foot springs,
        ``foot_force`` is None); the cross-check of the tie (:func:`feet_deck`).

    Raises
    ------
    InputError  bad band, feet off the mesh nodes; FEError  ccx failed or its output is short.
    """
    if not (0 < f_min_hz < f_max_hz):
        raise InputError(f"band: f_min={f_min_hz!r}, f_max={f_max_hz!r}; expected 0 < f_min < f_max [Hz]")
    if not (np.isfinite(foot_stiffness_n_m) and foot_stiffness_n_m > 0):
        raise InputError(f"foot_stiffness_n_m: {foot_stiffness_n_m!r}; expected a finite stiffness > 0 N/m")
    modes_max_hz = 3.0 * f_max_hz if modes_max_hz is None else float(modes_max_hz)
    points = dict(box.foot_points())
    for k, v in (extra_points or {}).items():
        if k in points:
            raise InputError(f"extra_points: {k!r} is a foot of the box; expected other labels")
        points[k] = v
    nodes = interface_nodes(panel, points)
    nev = int(nev) if nev is not None else _nev_guess(panel, modes_max_hz, extra=len(box.oscillators) + 3)
    cpu = wall = 0.0
    for _attempt in range(4):
        deck, info = feet_deck(panel, nodes, box, f_min_hz, f_max_hz, modes_max_hz, nev, points_per_interval, bias,
                               foot_stiffness_n_m, foot_tie)
        run = run_ccx(deck, jobname="feet", timeout_s=timeout_s, executable=executable)
        cpu += run.cpu_s
        wall += run.wall_s
        dat = parse_dat(run.dat)
        if not dat.frequency_hz:
            raise FEError("coupled feet run: no eigenvalue table in the .dat output")
        if dat.frequency_hz[0].size < nev:
            break
        nev = math.ceil(1.5 * nev)
    else:
        raise FEError(f"coupled feet run: all nev={nev} eigenpairs below {modes_max_hz} Hz after 4 attempts")
    f = dat.ssd_frequency_hz
    forces = _ssd_force_blocks(run.dat) if foot_tie == "spring" else [{}] * f.size
    if f.size < 2 or len(forces) != f.size:
        raise FEError(f"coupled feet run: {f.size} steady-state frequencies and {len(forces)} force outputs; expected "
                      "one force output per frequency of a grid")
    labels = tuple(nodes)
    ref, rot = info["ref"], info["rot"]
    try:
        u_if = np.array([[blk[nodes[d]][2] for d in labels] for blk in dat.ssd_displacements])
        u_ref = np.array([[blk[ref][2], blk[rot][0], blk[rot][1]] for blk in dat.ssd_displacements])
        rf = np.array([[blk[info["feet"][d]][2] for d in box.foot_labels()] for blk in forces]) \
            if foot_tie == "spring" else None
    except KeyError as exc:
        raise FEError(f"coupled feet run: node {exc} missing from the steady-state output") from None
    f_u, first = np.unique(f, return_index=True)
    w2 = (2 * np.pi * f_u)[:, None] ** 2
    base = np.array([1.0, 0.0, 0.0])
    return FeetFEResult(
        f_hz=f_u, ref_accel=base - w2 * u_ref[first], foot_force=None if rf is None else -rf[first],
        interface_accel=1.0 - w2 * u_if[first],
        foot_labels=tuple(box.foot_labels()), point_labels=labels, coupled_frequency_hz=dat.frequency_hz[0].copy(),
        cpu_s=cpu, wall_s=wall, nev=nev, nodes={"interface": dict(nodes), **info})


def impmob_feet_frf(carrier, unit, f_hz, *, use_residual: bool = True, damped_residual: bool | None = None):
    """Impedance/mobility transfer functions of a unit on ``carrier`` under unit base acceleration
    along z: ``(ref_accel (n_f, d), foot_force (n_f, k), interface_accel (n_f, n_dof))`` complex,
    in the units of :class:`FeetFEResult` (reference accelerations of a unit with an attachment,
    else its interface accelerations; forces carrier on unit)."""
    from ..model import CoupledSystem, Excitation
    from ..solver import solve
    from ..spectra import FlatSpectrum

    sysm = CoupledSystem(carrier, [unit], Excitation.base(FlatSpectrum(), "z"), use_residual=use_residual,
                         damped_residual=damped_residual)
    out = solve(sysm, np.asarray(f_hz, dtype=float), keep_transfer=True, check_truncation=False, include_free=False,
                include_modal=False)
    idx = [carrier.dof_index(d) for d in unit.interface_dofs]
    force = out.h_force[:, idx, 0]
    ref = out.h_reference[unit.name][:, :, 0] if unit.attachment is not None else out.h_accel[:, idx, 0]
    return ref, force, out.h_accel[:, :, 0]


#: the carrier cases of :func:`feet_validation`: (truncation as a multiple of the top frequency,
#: residual "none" / "static" / "damped")
VALIDATION_CASES = ((1.0, "none"), (1.0, "static"), (3.0, "static"), (3.0, "damped"))


@dataclass(frozen=True)
class FeetValidation:
    """:func:`feet_validation` output: the tables and the runs they come from.

    ``table``: one row per quantity (box reference z [g], rx, ry [rad/s^2], each foot force [N],
    and the single-point model's acceleration [g]), its CalculiX rms under a flat base ASD of
    1 g^2/Hz and the relative error [%] of impedance/mobility per carrier case (columns
    ``"<k>x"`` / ``"<k>x + res"`` / ``"<k>x + damped res"``: carrier modes to k x the top frequency,
    no / static / damped residual; ``"3x + damped res, deck carrier"`` with the carrier of
    :func:`impmob_uq.fe.user_deck.build_deck_carrier`). ``feet_vs_single``: the same box as a single
    point and on its feet (rms of the reference z acceleration, the total z force and the rocking,
    by CalculiX and by impedance/mobility, modes to 3x + damped residual).
    """

    table: object
    feet_vs_single: object
    carrier: object
    fe: FeetFEResult
    fe_single: object
    carrier_deck: object = None


def _g_rms(f_hz, h, scale=1.0):
    return scale * np.sqrt(np.trapezoid(np.abs(h) ** 2, f_hz, axis=0))


def feet_validation(panel: SandwichPanel, box: BoxOnFeet, f_min_hz: float, f_max_hz: float, *,
                    carrier_max_hz: float | None = None, coupled_modes_max_hz: float | None = None,
                    deck_carrier: bool = True, points_per_interval: int = 6, bias: float = 3.0,
                    executable: str | None = None) -> FeetValidation:
    """Oracle 4 of issue #11 end to end: the carrier from CalculiX at the feet and the box's centre,
    the coupled runs of the box on its feet and of its single-point model, and the tables of
    :class:`FeetValidation`.

    Parameters
    ----------
    carrier_max_hz : float [Hz], optional
        Carrier modes kept (:func:`impmob_uq.fe.carrier.compute_carrier`); default 3 x ``f_max_hz``.
    coupled_modes_max_hz : float [Hz], optional
        Modes the coupled CalculiX runs superpose; default 6 x ``f_max_hz`` (the reference's box
        motion then moves by < 1e-4 from 3x to 6x, the foot forces by up to 0.3 %).
    deck_carrier : bool
        Also the carrier built by :func:`impmob_uq.fe.user_deck.build_deck_carrier` from a deck of
        the bare panel (participation factors from its steady-state gravity step instead of the
        ``*FREQUENCY`` table): the table's last column, ``"3x + damped res, deck carrier"``.
    """
    import tempfile
    from pathlib import Path

    import pandas as pd

    from ..units import G0
    from .carrier import compute_carrier
    from .reference import coupled_frf_calculix

    fmax3 = 3.0 * f_max_hz if carrier_max_hz is None else float(carrier_max_hz)
    fmodes = 6.0 * f_max_hz if coupled_modes_max_hz is None else float(coupled_modes_max_hz)
    centre = {f"{box.name}.z": box.reference_m}
    points = {**box.foot_points(), **centre}
    carrier = compute_carrier(panel, points, fmax3, executable=executable).carrier
    carrier_deck = None
    if deck_carrier:
        from .user_deck import InterfacePoint, build_deck_carrier

        nodes = interface_nodes(panel, points)
        with tempfile.TemporaryDirectory(prefix="impmob_feet_") as tmp:
            path = Path(tmp) / "bare_panel.inp"
            path.write_text("\n".join(panel_deck_lines(panel)) + "\n")
            pts = [InterfacePoint(label[: -len(".z")], node=node, dofs=("z",)) for label, node in nodes.items()]
            carrier_deck, _ = build_deck_carrier(path, pts, fmax3, directions=("z",), executable=executable)
    fe = coupled_feet_frf_calculix(panel, box, f_min_hz, f_max_hz, extra_points=centre, modes_max_hz=fmodes,
                                   points_per_interval=points_per_interval, bias=bias, executable=executable)
    one = box.single_point_unit()
    fe1 = coupled_frf_calculix(panel, points, [one], f_min_hz, f_max_hz, modes_max_hz=fmodes,
                               points_per_interval=points_per_interval, bias=bias, executable=executable)
    i1 = list(fe1.dof_labels).index(one.interface_dofs[0])
    unit = box.unit()
    names = ([(f"{box.name} ref z", "g", 1.0), (f"{box.name} ref rx", "rad/s^2", G0),
              (f"{box.name} ref ry", "rad/s^2", G0)]
             + [(f"foot {lab} force", "N", G0) for lab in box.feet])
    fe_rms = np.concatenate([_g_rms(fe.f_hz, fe.ref_accel) * [1.0, G0, G0], _g_rms(fe.f_hz, fe.foot_force, G0)])
    fe1_rms = float(_g_rms(fe1.f_hz, fe1.h_accel[:, i1]))
    rows = [{"quantity": n, "unit": u, "calculix_rms": float(v)} for (n, u, _), v in zip(names, fe_rms)]
    rows.append({"quantity": f"{box.name} single point z", "unit": "g", "calculix_rms": fe1_rms})
    im = {}
    cases = [(carrier.truncated(m * f_max_hz), m, r, "") for m, r in VALIDATION_CASES]
    if carrier_deck is not None:
        cases.append((carrier_deck, 3.0, "damped", ", deck carrier"))
    for c, mult, resid, tag in cases:
        col = f"{mult:g}x" + {"none": "", "static": " + res", "damped": " + damped res"}[resid] + tag
        kw = {"use_residual": resid != "none", "damped_residual": resid == "damped"}
        ref, force, _ = impmob_feet_frf(c, unit, fe.f_hz, **kw)
        r1, _, _ = impmob_feet_frf(c, one, fe1.f_hz, **kw)
        v = np.concatenate([_g_rms(fe.f_hz, ref) * [1.0, G0, G0], _g_rms(fe.f_hz, force, G0),
                            [_g_rms(fe1.f_hz, r1[:, 0])]])
        for row, x, ref_v in zip(rows, v, [*fe_rms, fe1_rms]):
            row[col] = 100.0 * (float(x) / ref_v - 1.0)
        im[col] = (ref, force, r1)
    table = pd.DataFrame(rows)
    # what the feet change (the converged case)
    ref, force, r1 = im[f"{3.0:g}x + damped res"]
    _, f1, _ = impmob_feet_frf(carrier, one, fe1.f_hz)
    t = unit.attachment
    fz_feet_fe = _g_rms(fe.f_hz, fe.foot_force @ t[:, 0], G0)
    fz_feet_im = _g_rms(fe.f_hz, force @ t[:, 0], G0)
    mt1 = one.apparent_mass_matrix(2 * np.pi * fe1.f_hz)[:, 0, 0]
    fz_one_fe = _g_rms(fe1.f_hz, mt1 * fe1.h_accel[:, i1], G0)  # the point unit's force on the FE motion
    fz_one_im = _g_rms(fe1.f_hz, f1[:, 0], G0)
    cmp_rows = [
        {"quantity": "reference z acceleration", "unit": "g",
         "single_point_calculix": fe1_rms, "feet_calculix": float(fe_rms[0]),
         "single_point_impmob": float(_g_rms(fe1.f_hz, r1[:, 0])), "feet_impmob": float(_g_rms(fe.f_hz, ref[:, 0]))},
        {"quantity": "total z force on the unit", "unit": "N",
         "single_point_calculix": float(fz_one_fe), "feet_calculix": float(fz_feet_fe),
         "single_point_impmob": float(fz_one_im), "feet_impmob": float(fz_feet_im)},
    ]
    for k, d in ((1, "rx"), (2, "ry")):
        cmp_rows.append({"quantity": f"rocking {d}", "unit": "rad/s^2", "single_point_calculix": 0.0,
                         "feet_calculix": float(fe_rms[k]), "single_point_impmob": 0.0,
                         "feet_impmob": float(_g_rms(fe.f_hz, ref[:, k], G0))})
    return FeetValidation(table, pd.DataFrame(cmp_rows), carrier, fe, fe1, carrier_deck)
