"""Lateral membranes of the triaxial test: thin elastic strips as chains of deformable points.

Physics reference: Section II and Figure 1B of the seed paper (Mollon, Aubry & Schubnel):
the sample is "surrounded by two elastic membranes (left and right, which are used to
transmit the confining pressure without restricting the kinematic freedom of the sample)",
of Young's modulus 1 MPa, in Coulomb contact (friction 0.3) with the grains.

Each membrane is a strip of thickness h and modulus E_m along one lateral side, from the
bottom plate to the top plate, discretised into segments of length l (a few per grain).
Its interior vertices are deformable points with the lumped mass ρ_m h l; its two end
vertices belong to the plates (the strip is attached to them, Figure 1B), so that it
shortens with the sample.  Each segment is an axial spring

.. math::

    T = E_m h \\frac{\\ell - \\ell_0}{\\ell_0},\\qquad
    E = \\frac{E_m h}{2 \\ell_0} (\\ell - \\ell_0)^2,

and carries two contact nodes (Gauss points), so the membrane is both the node side and the
segment side of its contacts with the grains: grain nodes cannot cross the membrane and
membrane nodes cannot enter a grain, so a grain corner cannot pass through.  No bending
stiffness: E_m h^3 / 12 is 7e-7 N m for h = 0.2 mm, whose bending length under the
confinement, (E_m h^3 / (12 σ3))^(1/3), is 51 µm at σ3 = 5 MPa and 16 µm at 120 MPa, below
the segment length (240 µm in ``triaxial-small``, 60 µm at paper scale); at the scale of the
discretisation the strip is a string, and its axial stiffness E_m h = 200 N/m is 1e-6 of the
sample's.

Segments are oriented so that the grains are on the right of the tangent (the contact side):
the left membrane runs bottom to top, the right one top to bottom.  The confining pressure
acts on the other (outer) face, except on a segment turned back against its neighbours (a
Z-fold), which would be pushed outwards through the layer covering it (the strips have no
self-contact): it is unloaded (``pressure_forces`` in ``_dynamics_kernels``).  Without that,
the fold grows under σ3 (the 40 MPa ``triaxial-small`` run blew up at ε1 = 1.04 %).  A
bending stiffness would not hold it: E_m h^3 / (12 l) = 2.8e-3 N m/m per radian against a
pressure torque σ3 l^2 = 2.3 N m/m on a 240 µm segment at 40 MPa.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from ..model import GAUSS, KIND_MEMBRANE, Model

__all__ = ["Membranes", "add_membranes"]


class Membranes:
    """Indices of the two membranes in a :class:`Model`.

    Attributes
    ----------
    bodies : tuple of int
        Body ids (left, right).
    segments : ndarray of int
        All membrane segments (left then right).
    left_chain, right_chain : ndarray of int
        Vertex ids of each membrane from bottom to top (for the enclosed area).
    """

    def __init__(self, bodies, segments, left_chain, right_chain):
        self.bodies = bodies
        self.segments = segments
        self.left_chain = left_chain
        self.right_chain = right_chain


def add_membranes(
    model: Model,
    width: float,
    height: float,
    *,
    bottom: int,
    top: int,
    segment_length: float,
    thickness: float,
    modulus: float,
    density: float,
) -> tuple[Model, Membranes]:
    """A copy of ``model`` with a membrane on each lateral side of ``[0, W] x [0, H]``.

    Parameters
    ----------
    model : Model
        Grains and plates (the plates' inner faces at y = 0 and y = H).
    width, height : float
        Sample size W, H [m].
    bottom, top : int
        Plate bodies the membrane ends are attached to.
    segment_length : float
        Target membrane segment length [m] (rounded so that H is a whole number of them).
    thickness, modulus, density : float
        Strip thickness h [m], Young's modulus E_m [Pa], density ρ_m [kg/m^3].

    Returns
    -------
    Model, Membranes
    """
    for name, value in (("segment_length", segment_length), ("thickness", thickness),
                        ("modulus", modulus), ("density", density)):  # fmt: skip
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"membrane {name} is {value!r}; expected a positive number")
    n_seg = max(2, math.ceil(height / segment_length))
    length = height / n_seg
    ys = np.linspace(0.0, height, n_seg + 1)
    m = model
    nb = m.n_bodies
    nv = m.vert_body.size
    ns = m.seg_a.size
    npt = m.n_points
    vert_body, vert_local, vert_point = [m.vert_body], [m.vert_local], [m.vert_point]
    seg = {k: [getattr(m, k)] for k in ("seg_a", "seg_b", "seg_body", "seg_next", "seg_prev")}
    point_q, point_v, point_invm = [m.point_q], [m.point_v], [m.point_invm]
    spring = {k: [getattr(m, k)] for k in ("spring_a", "spring_b", "spring_l0", "spring_ea")}
    node = {k: [getattr(m, k)] for k in ("node_body", "node_xi", "node_weight", "node_seg")}
    body_q, body_mass = [m.body_q], [m.body_mass]
    chains = []
    seg_ids = []
    point_mass = density * thickness * length
    for side, x in enumerate((0.0, width)):
        body = nb + side
        # bottom -> top on the left, top -> bottom on the right: grains on the right
        order = ys if side == 0 else ys[::-1]
        ends = (bottom, top) if side == 0 else (top, bottom)
        v0 = nv + side * (n_seg + 1)
        p0 = npt + side * (n_seg - 1)
        vb = np.full(n_seg + 1, body, np.int64)
        vb[0], vb[-1] = ends
        vp = np.concatenate([[-1], p0 + np.arange(n_seg - 1), [-1]]).astype(np.int64)
        loc = np.zeros((n_seg + 1, 2))
        for k, plate in ((0, ends[0]), (n_seg, ends[1])):
            loc[k] = [x - m.body_q[plate, 0], order[k] - m.body_q[plate, 1]]  # plates at θ = 0
        vert_body.append(vb)
        vert_local.append(loc)
        vert_point.append(vp)
        pts = np.stack([np.full(n_seg - 1, x), order[1:-1]], axis=1)
        point_q.append(pts)
        point_v.append(np.zeros_like(pts))
        point_invm.append(np.full(n_seg - 1, 1.0 / point_mass))
        s0 = ns + side * n_seg
        ids = s0 + np.arange(n_seg)
        seg_ids.append(ids)
        seg["seg_a"].append(v0 + np.arange(n_seg))
        seg["seg_b"].append(v0 + 1 + np.arange(n_seg))
        seg["seg_body"].append(np.full(n_seg, body, np.int64))
        seg["seg_next"].append(np.append(ids[1:], -1))
        seg["seg_prev"].append(np.insert(ids[:-1], 0, -1))
        spring["spring_a"].append(v0 + np.arange(n_seg))
        spring["spring_b"].append(v0 + 1 + np.arange(n_seg))
        spring["spring_l0"].append(np.full(n_seg, length))
        spring["spring_ea"].append(np.full(n_seg, modulus * thickness))
        node["node_body"].append(np.full(2 * n_seg, body, np.int64))
        node["node_xi"].append(np.tile(GAUSS, n_seg))
        node["node_weight"].append(np.full(2 * n_seg, 0.5 * length))
        node["node_seg"].append(np.repeat(ids, 2))
        body_q.append([[x, 0.5 * height, 0.0]])
        body_mass.append([point_mass * (n_seg - 1)])
        chain = v0 + np.arange(n_seg + 1)
        chains.append(chain if side == 0 else chain[::-1])
    cat = {k: np.concatenate(v) for k, v in {**seg, **spring, **node}.items()}
    new = replace(
        m,
        body_q=np.concatenate(body_q),
        body_v=np.vstack([m.body_v, np.zeros((2, 3))]),
        body_invm=np.vstack([m.body_invm, np.zeros((2, 3))]),  # no rigid motion
        body_mass=np.concatenate(body_mass),
        body_radius=np.concatenate([m.body_radius, [0.0, 0.0]]),
        body_kind=np.concatenate([m.body_kind, [KIND_MEMBRANE, KIND_MEMBRANE]]).astype(np.uint8),
        vert_body=np.concatenate(vert_body),
        vert_local=np.concatenate(vert_local),
        vert_point=np.concatenate(vert_point),
        point_q=np.concatenate(point_q),
        point_v=np.concatenate(point_v),
        point_invm=np.concatenate(point_invm),
        **{k: v.astype(np.int64) if k in ("seg_a", "seg_b", "seg_body", "seg_next",
                                          "seg_prev", "spring_a", "spring_b", "node_body",
                                          "node_seg") else v for k, v in cat.items()},
    )  # fmt: skip
    return new, Membranes((nb, nb + 1), np.concatenate(seg_ids), chains[0], chains[1])
