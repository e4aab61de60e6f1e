"""The discrete model as global struct-of-arrays: bodies, vertices, segments, contact nodes.

Bodies are rigid (grains, plates).  Each body owns copies of its contour vertices (the
grains are conformal at the start, so neighbours' copies coincide), its contour segments
(counter-clockwise, so the outward normal is on the right of the tangent) and two contact
nodes per segment at the Gauss points :math:`\\xi = 1/2 \\mp 1/(2\\sqrt3)`, each with the
tributary length L/2.  The Gauss points integrate a linear gap distribution along an edge
exactly, moments included, and sit strictly inside the edge, so that a node of a conformal
assembly faces exactly one segment of one neighbour.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .tessellation import Tessellation

__all__ = ["Model", "build_model"]

GAUSS = (0.5 - 0.5 / np.sqrt(3.0), 0.5 + 0.5 / np.sqrt(3.0))


@dataclass
class Model:
    """Arrays of the discrete model (per unit out-of-plane width; SI units).

    Attributes
    ----------
    body_q, body_v : ndarray of shape (n_bodies, 3)
        Position (x, y [m], theta [rad]) and velocity (v_x, v_y [m/s], omega [rad/s]).
    body_invm : ndarray of shape (n_bodies, 3)
        Inverse mass [m/kg] and inverse moment of inertia [1/(kg m)]; 0 marks a direction
        whose motion is prescribed (plates).
    body_mass : ndarray of shape (n_bodies,)
        Mass per width [kg/m] (inf for plates).
    body_radius : ndarray of shape (n_bodies,)
        Largest distance of a vertex from the body's reference point [m].
    n_grains : int
        Bodies ``0 .. n_grains-1`` are grains, the others plates.
    vert_body, vert_local : ndarray of shape (n_vertices,), (n_vertices, 2)
        Owner and body-frame position of each vertex.
    seg_a, seg_b, seg_body, seg_next, seg_prev : ndarray of shape (n_segments,)
        Segment end vertices, owner, and the neighbouring segments along the contour.
    node_body, node_local, node_weight, node_seg : ndarray
        Contact nodes: owner, body-frame position, tributary length [m], own segment.
    grain_size : float
        Mean grain size d [m].
    """

    body_q: np.ndarray
    body_v: np.ndarray
    body_invm: np.ndarray
    body_mass: np.ndarray
    body_radius: np.ndarray
    n_grains: int
    vert_body: np.ndarray
    vert_local: np.ndarray
    seg_a: np.ndarray
    seg_b: np.ndarray
    seg_body: np.ndarray
    seg_next: np.ndarray
    seg_prev: np.ndarray
    node_body: np.ndarray
    node_local: np.ndarray
    node_weight: np.ndarray
    node_seg: np.ndarray
    grain_size: float

    @property
    def n_bodies(self) -> int:
        return self.body_q.shape[0]

    def vertex_positions(self) -> np.ndarray:
        """Current world positions of the vertices, shape (n_vertices, 2) [m]."""
        return _world(self.body_q, self.vert_body, self.vert_local)

    def node_positions(self) -> np.ndarray:
        """Current world positions of the contact nodes, shape (n_nodes, 2) [m]."""
        return _world(self.body_q, self.node_body, self.node_local)


def _world(q, owner, local):
    c = np.cos(q[owner, 2])
    s = np.sin(q[owner, 2])
    x = q[owner, 0] + c * local[:, 0] - s * local[:, 1]
    y = q[owner, 1] + s * local[:, 0] + c * local[:, 1]
    return np.stack([x, y], axis=1)


def _polygon_bodies(polygons):
    """Vertex, segment and node arrays of CCW polygons given as (n_i, 2) local arrays."""
    counts = np.array([p.shape[0] for p in polygons])
    first = np.concatenate([[0], np.cumsum(counts)[:-1]])
    body = np.repeat(np.arange(len(polygons)), counts)
    local = np.concatenate(polygons)
    pos_in = np.arange(local.shape[0]) - first[body]
    seg_a = np.arange(local.shape[0])
    seg_b = first[body] + (pos_in + 1) % counts[body]
    seg_next = seg_b.copy()  # segment k+1 starts at vertex k+1
    seg_prev = first[body] + (pos_in - 1) % counts[body]
    return body, local, seg_a, seg_b, seg_next, seg_prev


def build_model(
    tess: Tessellation,
    density: float,
    plate_thickness: float | None = None,
    plate_overhang: float | None = None,
    plates: bool = True,
) -> Model:
    """Grains from a tessellation, optionally between a bottom and a top rigid plate.

    Parameters
    ----------
    tess : Tessellation
        Conformal polygons filling ``[0, W] x [0, H]``.
    density : float
        Grain density ρ [kg/m^3].
    plate_thickness, plate_overhang : float, optional
        Plate size [m] (defaults: 2 d and W/2 beyond each side).
    plates : bool
        Add the plates (bodies ``n_grains`` = bottom, ``n_grains + 1`` = top).
    """
    if not (np.isfinite(density) and density > 0):
        raise ValueError(f"density is {density!r}; expected a positive density [kg/m^3]")
    area, centroid, polar = tess.properties()
    n = tess.n_cells
    d = float(np.sqrt(tess.width * tess.height / n))
    polygons = [tess.cell(i) - centroid[i] for i in range(n)]
    q = np.zeros((n, 3))
    q[:, :2] = centroid
    mass = density * area
    invm = np.stack([1.0 / mass, 1.0 / mass, 1.0 / (density * polar)], axis=1)
    if plates:
        t = 2 * d if plate_thickness is None else plate_thickness
        o = 0.5 * tess.width if plate_overhang is None else plate_overhang
        w = tess.width
        for y0, y1 in ((-t, 0.0), (tess.height, tess.height + t)):
            rect = np.array([[-o, y0], [w + o, y0], [w + o, y1], [-o, y1]])
            c = rect.mean(axis=0)
            polygons.append(rect - c)
            q = np.vstack([q, [c[0], c[1], 0.0]])
        mass = np.concatenate([mass, [np.inf, np.inf]])
        invm = np.vstack([invm, np.zeros((2, 3))])
    body, local, seg_a, seg_b, seg_next, seg_prev = _polygon_bodies(polygons)
    seg_body = body.copy()
    radius = np.zeros(len(polygons))
    np.maximum.at(radius, body, np.hypot(local[:, 0], local[:, 1]))
    grain_seg = np.flatnonzero(seg_body < n)
    a = local[seg_a[grain_seg]]
    b = local[seg_b[grain_seg]]
    length = np.hypot(*(b - a).T)
    node_local = np.concatenate([a + g * (b - a) for g in GAUSS])
    node_seg = np.concatenate([grain_seg, grain_seg])
    order = np.argsort(node_seg, kind="stable")  # nodes follow their segments (and bodies)
    return Model(
        body_q=q,
        body_v=np.zeros_like(q),
        body_invm=invm,
        body_mass=mass,
        body_radius=radius,
        n_grains=n,
        vert_body=body.astype(np.int64),
        vert_local=local,
        seg_a=seg_a.astype(np.int64),
        seg_b=seg_b.astype(np.int64),
        seg_body=seg_body.astype(np.int64),
        seg_next=seg_next.astype(np.int64),
        seg_prev=seg_prev.astype(np.int64),
        node_body=seg_body[node_seg][order].astype(np.int64),
        node_local=node_local[order],
        node_weight=np.concatenate([0.5 * length, 0.5 * length])[order],
        node_seg=node_seg[order].astype(np.int64),
        grain_size=d,
    )
