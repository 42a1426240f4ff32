"""Laminated and orthotropic shells of a Nastran deck (PCOMP, MAT8) for CalculiX 2.20.

Used by :mod:`impmob_uq.fe.nastran_bdf`. What CalculiX 2.20 does, measured with tiny runs
(simply supported [0/90]s plate, eccentric-mass cantilever strip):

* ``*SHELL SECTION, COMPOSITE`` is refused on S4 ("only for S8R or S6"), and on S8R it cannot
  live in a model with MASS, SPRING or T3D2 elements (``*ERROR in changekon: element type
  unknown``): a deck with CONM2s, springs or rods, or the deck carrier builder's connection
  springs, would not run. It is not used.
* Shell elements stacked on the same nodes, each with its own ``OFFSET``, give exactly the
  composite section's frequencies (S8R, [0/90]s plate: identical to 4 digits). CalculiX ties
  the expanded nodes of every such grid rigidly (a "knot"), which honours the offsets; a lone
  shell element's ``OFFSET`` is ignored (an eccentric strip with OFFSET = +-0.5 ran as
  OFFSET = 0). ``OFFSET`` is the position of the nodes' (reference) surface from the element's
  mid-surface in units of its thickness, positive along the normal: material whose mid-surface
  sits at z along the normal has ``OFFSET = -z / t``.
* The knot holds the thickness, so a ply with a Poisson coupling to the thickness direction is
  too stiff (plane strain through the thickness: +4.8 % on the frequency of a steel strip). The
  ply materials are therefore written with nu13 = nu23 = 0 (below): the in-plane stiffness of
  every ply is then exactly the plane-stress one of MAT8/MAT1, whatever the knot does.

So a PCOMP becomes one S4/S3 element per ply (consecutive plies of the same material and angle
merged, a single ply split in two so that the knot exists) on the CQUAD4/CTRIA3's own GRIDs,
each with the ply's material, thickness, ``OFFSET`` and an ``*ORIENTATION`` whose axes are the
ply's fibre direction, the in-plane normal to it and the element normal. The mesh stays linear
(no mid-side nodes), interface points, RBE2/RBE3, CONM2 and springs stay on the GRIDs.

Nastran conventions followed: element normal z from the corner order (G1 G2 G3 [G4]); plies
listed from the bottom (-z) up, Z0 the bottom surface's distance from the reference plane
(default -T/2), the element's ZOFFS added; material x axis at THETA from the G1 -> G2 edge
(projected on the element plane), or the projection of the MCID frame's x axis; ply angles
THETAi about z from that axis. LAM = SYM mirrors the listed plies (the last listed is next to
the mid-plane); MEM, BEND, SMEAR and SMCORE are refused.

MAT8 to CalculiX engineering constants (E1, E2, E3, nu12, nu13, nu23, G12, G13, G23):
E1, E2, NU12, G12 as given, G13 = G1Z and G23 = G2Z (blank: G12, a transversely isotropic
ply; pyNastran reads a blank G1Z/G2Z as 1e8, so exactly 1e8 is taken as blank),
E3 = E2 (transversely isotropic about the fibre) and nu13 = nu23 = 0 (see above: MAT8 has no
through-thickness data, shell theory has no through-thickness normal strain coupling). A MAT1
ply is E, E, E, nu, 0, 0, G, G, G. NSM of the PCOMP is spread over the plies' density.
Core shear: each ply is its own brick, so a sandwich core's transverse shear flexibility is
modelled, a little less than by the sandwich closed form on short wavelengths (0.3 mm aluminium
faces on a 6 mm core of G = 400 MPa, 0.4 x 0.3 m: the first two modes +0.5 and +1.7 %, the 3rd
and 4th +3.2, +4.0 % against Allen's thin-face sandwich plate; a softer core, 10 mm of 150-200
MPa, gives +8 % on the first mode: check a shear-soft panel against its test or Nastran).
Offsets: the bending of an eccentric strip with ZOFFS matches the same strip with its GRIDs on
the mid-surface to 2e-3; its twist and in-plane modes come out about 3 % stiff.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .nastran_bdf import BdfCardError

__all__ = [
    "Layer",
    "PlyMaterial",
    "laminate_layers",
    "ply_axes",
    "ply_material",
    "shell_frame",
]

#: what pyNastran stores for a blank MAT8 G1Z/G2Z
PYNASTRAN_BLANK_SHEAR = 1.0e8


@dataclass(frozen=True)
class PlyMaterial:
    """Orthotropic engineering constants of a ply [Pa] and its density [kg/m^3] (SI)."""

    e1: float
    e2: float
    e3: float
    nu12: float
    nu13: float
    nu23: float
    g12: float
    g13: float
    g23: float
    rho: float

    def with_density(self, rho: float) -> PlyMaterial:
        return PlyMaterial(self.e1, self.e2, self.e3, self.nu12, self.nu13, self.nu23, self.g12, self.g13, self.g23,
                           float(rho))

    def elastic_lines(self, fmt) -> str:
        """The ``*ELASTIC, TYPE=ENGINEERING CONSTANTS`` block (``fmt`` formats a float)."""
        first = ", ".join(fmt(v) for v in (self.e1, self.e2, self.e3, self.nu12, self.nu13, self.nu23, self.g12,
                                           self.g13))
        return f"*ELASTIC, TYPE=ENGINEERING CONSTANTS\n{first}\n{fmt(self.g23)}, 0."


def ply_material(mat, stress_pa: float, density_kg_m3: float) -> PlyMaterial:
    """A MAT1 or MAT8 card as a CalculiX ply material in SI (see the module docstring)."""
    if mat.type == "MAT1":
        e, nu, g = mat.e, mat.nu, mat.g
        if e is None or e <= 0:
            raise InputError(f"MAT1 {mat.mid}: E = {e!r}; expected > 0")
        if nu is None:
            nu = e / (2 * g) - 1.0
        if g is None or g <= 0:
            g = e / (2 * (1 + nu))
        s = stress_pa
        return PlyMaterial(e * s, e * s, e * s, float(nu), 0.0, 0.0, g * s, g * s, g * s,
                           float(mat.rho or 0.0) * density_kg_m3)
    if mat.type == "MAT8":
        e1, e2, nu12, g12 = (float(v or 0.0) for v in (mat.e11, mat.e22, mat.nu12, mat.g12))
        for name, v in (("E1", e1), ("E2", e2), ("G12", g12)):
            if v <= 0:
                raise InputError(f"MAT8 {mat.mid}: {name} = {v!r}; expected > 0")
        if not (nu12 * nu12 * e2 / e1 < 1.0):
            raise InputError(f"MAT8 {mat.mid}: NU12 = {nu12!r}; expected NU12^2 E2/E1 < 1 (a positive-definite ply)")
        g1z = float(mat.g1z) if mat.g1z is not None and float(mat.g1z) != PYNASTRAN_BLANK_SHEAR else g12
        g2z = float(mat.g2z) if mat.g2z is not None and float(mat.g2z) != PYNASTRAN_BLANK_SHEAR else g12
        if g1z <= 0 or g2z <= 0:
            raise InputError(f"MAT8 {mat.mid}: G1Z = {mat.g1z!r}, G2Z = {mat.g2z!r}; expected > 0")
        s = stress_pa
        return PlyMaterial(e1 * s, e2 * s, e2 * s, nu12, 0.0, 0.0, g12 * s, g1z * s, g2z * s,
                           float(mat.rho or 0.0) * density_kg_m3)
    raise BdfCardError(f"material {mat.mid} is a {mat.type}; a laminate ply must be a MAT1 or MAT8")


@dataclass(frozen=True)
class Layer:
    """One element layer of a laminate: material id, thickness and angle (deck units, degrees)."""

    mid: int
    t: float
    theta_deg: float


def laminate_layers(prop) -> tuple[list[Layer], float, float]:
    """(layers bottom to top, Z0, total thickness) of a PCOMP, in deck units.

    LAM = SYM mirrors the listed plies; consecutive plies of the same material and angle are
    merged; a laminate of one layer is split in two equal layers (see the module docstring).
    """
    lam = (prop.lam or "").strip().upper()
    if lam not in ("", "SYM"):
        raise BdfCardError(f"PCOMP {prop.pid}: LAM = {lam!r}; the converter translates LAM = blank or SYM (MEM, BEND, "
                           "SMEAR and SMCORE change which plies carry membrane or bending loads)")
    plies = []
    for mid, t, th in zip(prop.mids, prop.thicknesses, prop.thetas):
        t = float(t)
        if t <= 0:
            raise InputError(f"PCOMP {prop.pid}: ply thickness {t!r}; expected > 0")
        plies.append(Layer(int(mid), t, float(th or 0.0)))
    if not plies:
        raise InputError(f"PCOMP {prop.pid}: no plies")
    if lam == "SYM":
        plies = plies + plies[::-1]
    total = sum(p.t for p in plies)
    z0 = float(prop.z0) if prop.z0 is not None else -0.5 * total
    merged: list[Layer] = []
    for p in plies:
        if merged and merged[-1].mid == p.mid and merged[-1].theta_deg == p.theta_deg:
            merged[-1] = Layer(p.mid, merged[-1].t + p.t, p.theta_deg)
        else:
            merged.append(p)
    if len(merged) == 1:
        half = Layer(merged[0].mid, 0.5 * merged[0].t, merged[0].theta_deg)
        merged = [half, half]
    return merged, z0, total


def shell_frame(xyz: np.ndarray, theta_mcid, coords, eid: int) -> tuple[np.ndarray, np.ndarray]:
    """(unit normal, unit material x axis) of a CQUAD4/CTRIA3 with corner positions ``xyz``.

    The normal follows the corner order; the material x axis is at THETA (a float, degrees)
    from the G1 -> G2 edge projected on the element plane, or the projection of the x axis of
    the frame MCID (an int) on that plane.
    """
    x = np.asarray(xyz, float)
    if len(x) == 4:
        n = np.cross(x[2] - x[0], x[3] - x[1])
    else:
        n = np.cross(x[1] - x[0], x[2] - x[0])
    if np.linalg.norm(n) <= 0:
        raise InputError(f"shell {eid}: degenerate element (zero area)")
    n = n / np.linalg.norm(n)
    edge = x[1] - x[0]
    edge = edge - (edge @ n) * n
    edge = edge / np.linalg.norm(edge)
    if isinstance(theta_mcid, (int, np.integer)):
        cid = int(theta_mcid)
        coord = coords.get(cid)
        if coord is None:
            raise InputError(f"shell {eid}: MCID = {cid} is not a coordinate frame of the deck")
        if coord.Type != "R" and cid != 0:
            raise BdfCardError(f"shell {eid}: MCID = {cid} is a {coord.Type} frame; the converter takes the x axis of a "
                               "rectangular MCID")
        ax = np.asarray(coord.beta(), float)[0] if cid else np.array([1.0, 0.0, 0.0])
        v = ax - (ax @ n) * n
        if np.linalg.norm(v) <= 1e-6:
            raise InputError(f"shell {eid}: the x axis of MCID {cid} is normal to the element")
        return n, v / np.linalg.norm(v)
    th = math.radians(float(theta_mcid or 0.0))
    return n, _rotate(edge, n, th)


def _rotate(v: np.ndarray, n: np.ndarray, angle: float) -> np.ndarray:
    """``v`` (in the plane normal to ``n``) turned by ``angle`` [rad] about ``n``."""
    return math.cos(angle) * v + math.sin(angle) * np.cross(n, v)


def ply_axes(normal: np.ndarray, x_material: np.ndarray, theta_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The two vectors of a CalculiX ``*ORIENTATION, SYSTEM=RECTANGULAR`` whose axes are the
    ply's fibre (1), the in-plane normal to it (2) and the element normal (3)."""
    f = _rotate(x_material, normal, math.radians(theta_deg))
    return f, np.cross(normal, f)
