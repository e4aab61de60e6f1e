"""Graded triangle meshes of polygons (the half-samples and loading blocks).

Physics reference: Section III and Figure 7 of the seed paper: "the discretization of the
continuum zone is refined in the neighbourhood of the discrete one".  A mesh here is fine
(element size ``h_min``, about the grain size) along one *frontier* edge of a simple
polygon, the side the grain layer is tied to, and coarsens away from it, the size growing
by the ratio ``growth`` from one layer of elements to the next, up to ``h_max``:

.. math:: h(d) = \\min(h_{min} + (g - 1)\\, d,\\; h_{max}),

with d the distance to the frontier line (a geometric sequence of layers: the layer at
distance :math:`d_j` has size :math:`h_j = h_{min} g^j` and :math:`d_{j+1} = d_j + h_j`).
Points are laid in rows parallel to the frontier, staggered by half a spacing (nearly
equilateral triangles), with a seeded jitter of ``jitter`` h on the interior points so that
no four points are cocircular (Delaunay would otherwise pick diagonals by round-off), plus
points along every edge of the polygon at the local size; the frontier edge gets exactly
``round(L / h_min)`` equal segments.  The triangles are ``scipy.spatial.Delaunay`` of these
points, which for a convex polygon with points on its edges tile it exactly; for a
non-convex one the triangles outside are dropped and the boundary is checked edge by
edge.  The same
polygon, sizes and seed give the same mesh, bit for bit.

Why linear triangles (CST): the patch test holds exactly on any mesh, graded and distorted
ones included; one integration point and a constant strain per element make the explicit
force kernel a few dozen flops; they mesh the parallelograms and trapezoids of an inclined
sawcut without mapping; and the lumped mass ρA/3 per corner is the standard, positive one.
Their stiffness in bending is not an issue here: ν = 0.29 is far from incompressible, and
the fine elements along the fault, where the stress gradients are, are about one grain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from matplotlib.path import Path
from scipy.spatial import Delaunay

__all__ = ["Mesh", "MeshError", "graded_mesh", "mesh_quality"]


class MeshError(ValueError, RuntimeError):
    """A polygon the mesher could not mesh (its message says what failed).  A
    ``ValueError``, as for any input that cannot be used; a ``RuntimeError`` too, as the
    mesher raised before."""


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh.

    Attributes
    ----------
    nodes : ndarray of shape (n_nodes, 2)
        Node positions [m].
    triangles : ndarray of shape (n_triangles, 3)
        Node ids of every triangle, counter-clockwise.
    boundary : ndarray of shape (n_boundary,)
        Node ids of the boundary loop, counter-clockwise (edge k joins ``boundary[k]`` and
        ``boundary[k + 1]``, the last one back to ``boundary[0]``); it starts at the first
        node of the frontier edge when the mesh has one.
    frontier : ndarray of shape (n_frontier,)
        Node ids along the frontier edge, in the polygon's (counter-clockwise) order;
        empty when no frontier was given.
    periodic_pairs : ndarray of shape (n_pairs, 2)
        A mesh periodic along x: node ids (left, right) of the nodes on the sides x = x0
        and x = x0 + period, at the same heights, bottom to top (corners included); the
        right node is the left one's image.  Empty for other meshes.
    """

    nodes: np.ndarray
    triangles: np.ndarray
    boundary: np.ndarray
    frontier: np.ndarray
    periodic_pairs: np.ndarray = None

    def __post_init__(self):
        if self.periodic_pairs is None:
            object.__setattr__(self, "periodic_pairs", np.zeros((0, 2), np.int64))

    @property
    def n_nodes(self) -> int:
        return self.nodes.shape[0]

    @property
    def n_triangles(self) -> int:
        return self.triangles.shape[0]

    def areas(self) -> np.ndarray:
        """Signed area of every triangle [m^2] (positive: counter-clockwise)."""
        p = self.nodes[self.triangles]
        e1 = p[:, 1] - p[:, 0]
        e2 = p[:, 2] - p[:, 0]
        return 0.5 * (e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])

    def edge_lengths(self) -> np.ndarray:
        """Lengths of the three edges of every triangle, shape (n_triangles, 3) [m]."""
        p = self.nodes[self.triangles]
        return np.linalg.norm(p[:, [1, 2, 0]] - p, axis=2)

    def boundary_edges(self) -> np.ndarray:
        """Boundary edges as node pairs, shape (n_boundary, 2), counter-clockwise."""
        return np.stack([self.boundary, np.roll(self.boundary, -1)], axis=1)

    def transformed(self, rotation_deg: float = 0.0, shift=(0.0, 0.0)) -> Mesh:
        """The mesh rotated by ``rotation_deg`` about the origin, then shifted [m]."""
        c, s = np.cos(np.radians(rotation_deg)), np.sin(np.radians(rotation_deg))
        x, y = self.nodes[:, 0], self.nodes[:, 1]
        nodes = np.stack([c * x - s * y + shift[0], s * x + c * y + shift[1]], axis=1)
        return Mesh(nodes, self.triangles, self.boundary, self.frontier)


def mesh_quality(mesh: Mesh) -> dict:
    """Smallest angle [deg], largest aspect ratio (longest edge / height on it), smallest and
    largest edge [m]."""
    p = mesh.nodes[mesh.triangles]
    lengths = mesh.edge_lengths()
    angles = []
    for k in range(3):
        u = p[:, (k + 1) % 3] - p[:, k]
        v = p[:, (k + 2) % 3] - p[:, k]
        cos = np.einsum("ij,ij->i", u, v) / (np.linalg.norm(u, axis=1) * np.linalg.norm(v, axis=1))
        angles.append(np.degrees(np.arccos(np.clip(cos, -1, 1))))
    area = mesh.areas()
    longest = lengths.max(axis=1)
    return {
        "min_angle_deg": float(np.min(angles)),
        "max_aspect": float(np.max(longest**2 / (2 * area))),
        "h_min": float(lengths.min()),
        "h_max": float(lengths.max()),
    }


def _segments_cross(p1, p2, q1, q2):
    def orient(a, b, c):
        return (b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])

    d1, d2 = orient(q1, q2, p1), orient(q1, q2, p2)
    d3, d4 = orient(p1, p2, q1), orient(p1, p2, q2)
    return d1 * d2 < 0 and d3 * d4 < 0


def _check_polygon(polygon):
    poly = np.asarray(polygon, dtype=np.float64)
    if poly.ndim != 2 or poly.shape[1] != 2 or poly.shape[0] < 3:
        raise ValueError(f"polygon has shape {poly.shape}; expected (n >= 3, 2) vertices [m]")
    if not np.all(np.isfinite(poly)):
        raise ValueError("polygon has non-finite vertices; expected finite coordinates [m]")
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    e = np.roll(poly, -1, axis=0) - poly
    length = np.linalg.norm(e, axis=1)
    if area <= 0 or np.any(length <= 1e-9 * length.max()):
        raise ValueError(
            f"polygon has signed area {area:.3g} m^2 (or a zero-length edge); expected a "
            "simple polygon in counter-clockwise order"
        )
    n = poly.shape[0]
    for i in range(n):
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:
                continue
            if _segments_cross(poly[i], poly[(i + 1) % n], poly[j], poly[(j + 1) % n]):
                raise ValueError(
                    f"polygon edges {i} and {j} cross; expected a simple polygon in "
                    "counter-clockwise order"
                )
    return poly


def _distance_to_edges(points, poly):
    """Distance of every point to the nearest polygon edge (segments), shape (n,)."""
    a = poly
    e = np.roll(poly, -1, axis=0) - poly
    rel = points[:, None, :] - a[None]
    t = np.clip(np.einsum("pkj,kj->pk", rel, e) / np.einsum("kj,kj->k", e, e), 0.0, 1.0)
    diff = rel - t[..., None] * e[None]
    return np.sqrt((diff**2).sum(axis=2)).min(axis=1)


def _edge_points(a, b, size, exact_n=None):
    """Points strictly inside the edge a-b, spaced by ``size(point)`` (or ``exact_n``
    equal segments)."""
    length = float(np.linalg.norm(b - a))
    if exact_n is not None:
        s = np.arange(1, exact_n) / exact_n
        return a + s[:, None] * (b - a)
    # march along the edge with the local size, then stretch the steps to end exactly at b
    s = [0.0]
    while s[-1] < length:
        p = a + (s[-1] / length) * (b - a)
        s.append(s[-1] + float(size(p[None])[0]))
    if len(s) > 2 and (s[-1] - length) > 0.5 * (s[-1] - s[-2]):
        s.pop()  # the last step overshoots by more than half: drop it, stretch the rest
    s = np.asarray(s) * (length / s[-1])
    return a + (s[1:-1, None] / length) * (b - a)


def graded_mesh(
    polygon,
    h_min: float,
    *,
    frontier: int | None = 0,
    growth: float = 1.25,
    h_max: float | None = None,
    jitter: float = 0.1,
    seed: int = 0,
    periodic: bool = False,
) -> Mesh:
    """Graded triangle mesh of a simple polygon, fine along its frontier edge.

    Parameters
    ----------
    polygon : array_like of shape (n, 2)
        Vertices [m] of a simple polygon, counter-clockwise (non-convex ones are meshed by
        dropping the Delaunay triangles outside; a missed boundary edge is an error).
    h_min : float
        Element size on the frontier edge [m] (about the grain size).
    frontier : int or None
        Index k of the frontier edge (from vertex k to vertex k + 1); None for a uniform mesh
        of size ``h_min``.
    growth : float
        Size ratio between successive element layers away from the frontier (>= 1).
    h_max : float, optional
        Largest element size [m] (default: no cap below the polygon's size).
    jitter : float
        Random displacement of the interior points, as a fraction of the local size
        (0 <= jitter <= 0.25), from ``numpy.random.default_rng(seed)``.
    seed : int
        Seed of the jitter.
    periodic : bool
        The polygon is an axis-aligned rectangle, counter-clockwise from its lower-left
        corner, to be periodic along x: its left side gets exactly the points of its right
        side (so that the two sides pair node for node, ``Mesh.periodic_pairs``).

    Returns
    -------
    Mesh
    """
    poly = _check_polygon(polygon)
    if periodic:
        x0, y0 = poly[0]
        x1, y1 = poly[2]
        rect = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        if poly.shape[0] != 4 or not np.array_equal(poly, rect):
            raise ValueError(
                "a periodic mesh needs an axis-aligned rectangle given counter-clockwise "
                f"from its lower-left corner; got {poly.tolist()}"
            )
    for name, value, lo in (("h_min", h_min, 0.0), ("growth", growth, 1.0)):
        if not (np.isfinite(value) and value >= lo) or (name == "h_min" and value <= 0):
            raise ValueError(f"mesh {name} is {value!r}; expected a finite number >= {lo}")
    if not 0.0 <= jitter <= 0.25:
        raise ValueError(f"mesh jitter is {jitter!r}; expected 0 <= jitter <= 0.25")
    n_v = poly.shape[0]
    extent = float(np.max(np.ptp(poly, axis=0)))
    h_cap = extent if h_max is None else float(h_max)
    if not (np.isfinite(h_cap) and h_cap >= h_min):
        raise ValueError(f"mesh h_max is {h_max!r}; expected >= h_min = {h_min!r} m")
    if frontier is None:
        origin, tangent = poly[0], (poly[1] - poly[0]) / np.linalg.norm(poly[1] - poly[0])
        graded = False
    else:
        if not 0 <= int(frontier) < n_v:
            raise ValueError(f"mesh frontier is {frontier!r}; expected an edge index 0..{n_v - 1}")
        frontier = int(frontier)
        a, b = poly[frontier], poly[(frontier + 1) % n_v]
        origin, tangent = a, (b - a) / np.linalg.norm(b - a)
        graded = True
    normal = np.array([-tangent[1], tangent[0]])  # into the polygon (CCW: interior on the left)

    def size(points):
        if not graded:
            return np.full(points.shape[0], float(h_min))
        d = np.maximum((points - origin) @ normal, 0.0)
        return np.minimum(h_min + (growth - 1.0) * d, h_cap)

    # boundary points: polygon vertices, then each edge at the local size
    boundary = []
    frontier_ids = None
    for k in range(n_v):
        a, b = poly[k], poly[(k + 1) % n_v]
        if graded and k == frontier:
            n_seg = max(1, round(float(np.linalg.norm(b - a)) / h_min))
            inner = _edge_points(a, b, size, exact_n=n_seg)
        elif periodic and k == 1:
            # marched from the end nearer the frontier, so that the seam is as fine as
            # the rows it crosses
            d_a, d_b = (float((p - origin) @ normal) for p in (a, b))
            inner = _edge_points(b, a, size)[::-1] if d_b < d_a else _edge_points(a, b, size)
        elif periodic and k == 3:
            # the left side repeats the right side's points (k = 1), top to bottom
            right = boundary[1][1:]
            inner = np.column_stack([np.full(len(right), poly[0, 0]), right[::-1, 1]])
        else:
            inner = _edge_points(a, b, size)
        start = sum(len(x) for x in boundary)
        boundary.append(np.vstack([a[None], inner]))
        if graded and k == frontier:
            frontier_ids = start + np.arange(len(inner) + 2)  # a, inner..., b
    bpts = np.vstack(boundary)
    n_b = bpts.shape[0]
    if frontier_ids is not None:
        frontier_ids = frontier_ids % n_b
    # interior rows parallel to the frontier line, staggered, clipped to the polygon
    rng = np.random.default_rng(seed)
    rel = poly - origin
    s_lo, s_hi = float((rel @ tangent).min()), float((rel @ tangent).max())
    d_lo, d_hi = float((rel @ normal).min()), float((rel @ normal).max())
    # rows behind the frontier line (parts of a non-convex polygon beyond the frontier
    # edge's ends) at the finest size, then graded rows in front of it
    levels = [(-k * float(h_min), float(h_min)) for k in range(int(-d_lo / h_min), 0, -1)]
    d = 0.0
    while d < d_hi:
        h = float(min(h_min + (growth - 1.0) * d, h_cap)) if graded else float(h_min)
        levels.append((d, h))
        d += h
    inside = Path(np.vstack([poly, poly[:1]]), closed=True)
    inner = []
    for parity, (d, h) in enumerate(levels):
        offset = 0.5 * h * (parity % 2)
        s = np.arange(s_lo + offset, s_hi + h, h)
        pts = origin + s[:, None] * tangent + d * normal
        pts = pts + jitter * h * rng.uniform(-1.0, 1.0, size=pts.shape)
        # keep points inside, at least h/2 from every edge (no slivers against the
        # boundary points)
        keep = inside.contains_points(pts) & (_distance_to_edges(pts, poly) > 0.5 * h)
        inner.append(pts[keep])
    ipts = np.vstack(inner) if inner else np.zeros((0, 2))
    points = np.vstack([bpts, ipts])
    simplices, area = _triangles(points, inside, size, ghosts=False)
    h_local = size(points[simplices].mean(axis=1))
    if np.any(area < 1e-6 * h_local**2):
        # collinear points on the convex hull (a straight stretch of the polygon's boundary
        # that the hull follows, e.g. a sawcut's exposed fault piece in line with the cut)
        # can give flat Delaunay triangles; with ghost points outside the polygon those
        # points are no longer on the hull, and the triangles inside it are proper
        simplices, area = _triangles(points, inside, size, ghosts=True)
        h_local = size(points[simplices].mean(axis=1))
    if np.any(area < 1e-6 * h_local**2):
        raise MeshError(
            f"mesh has {int(np.sum(area < 1e-6 * h_local**2))} degenerate triangles; expected none"
        )
    mesh_boundary = np.arange(n_b, dtype=np.int64)
    if frontier_ids is not None:
        mesh_boundary = np.roll(mesh_boundary, -int(frontier_ids[0]))
    pairs = None
    if periodic:
        # boundary points: corner 0, bottom..., corner 1, right..., corner 2, top..., corner 3,
        # left... (the right side's heights, top to bottom)
        start = np.cumsum([0] + [len(b) for b in boundary])
        right = np.concatenate([[start[1]], start[1] + 1 + np.arange(len(boundary[1]) - 1),
                                [start[2]]])  # fmt: skip
        left = np.concatenate([[start[0]], start[3] + np.arange(len(boundary[3]))[::-1]])
        left = np.concatenate([left[:1], left[1:][np.argsort(points[left[1:], 1])]])
        pairs = np.column_stack([left, right]).astype(np.int64)
        if not np.allclose(points[pairs[:, 1]] - points[pairs[:, 0]], [x1 - x0, 0.0],
                           rtol=0, atol=1e-12 * (x1 - x0)):  # fmt: skip
            raise AssertionError("periodic mesh sides do not pair")
    out = Mesh(
        nodes=points,
        triangles=simplices,
        boundary=mesh_boundary,
        frontier=np.zeros(0, np.int64) if frontier_ids is None else frontier_ids.astype(np.int64),
        periodic_pairs=pairs,
    )
    _check_boundary(out)
    return out


def _triangles(points, inside, size, ghosts):
    """Delaunay triangles of ``points`` inside the polygon (``inside``, a matplotlib Path),
    counter-clockwise, and their areas; ``ghosts``: with four extra points far outside the
    polygon's bounding box (then dropped with the triangles that use them)."""
    pts = points
    if ghosts:
        lo, hi = points.min(axis=0), points.max(axis=0)
        c, r = 0.5 * (lo + hi), float(np.max(hi - lo))
        pts = np.vstack([points, c + 3.0 * r * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])])
    tri = Delaunay(pts, qhull_options="Qbb Qc Qz Q12")
    if len(tri.coplanar):
        raise MeshError(
            f"mesh generation dropped {len(tri.coplanar)} coincident points (sizes too small "
            "for the polygon?)"
        )
    simplices = tri.simplices.astype(np.int64)
    simplices = simplices[(simplices < points.shape[0]).all(axis=1)]
    p = points[simplices]
    area = 0.5 * ((p[:, 1, 0] - p[:, 0, 0]) * (p[:, 2, 1] - p[:, 0, 1])
                  - (p[:, 1, 1] - p[:, 0, 1]) * (p[:, 2, 0] - p[:, 0, 0]))  # fmt: skip
    flip = area < 0
    simplices[flip] = simplices[flip][:, [0, 2, 1]]
    area = np.abs(area)
    # a non-convex polygon: drop the triangles of the convex hull outside it
    inner_tri = inside.contains_points(p.mean(axis=1))
    return simplices[inner_tri], area[inner_tri]


def _check_boundary(mesh: Mesh) -> None:
    """The boundary loop is exactly the set of edges used by one triangle, each in the
    counter-clockwise direction of that triangle (a non-convex polygon whose boundary
    Delaunay did not respect fails here)."""
    t = mesh.triangles
    edges = np.concatenate([t[:, [0, 1]], t[:, [1, 2]], t[:, [2, 0]]])
    n = mesh.n_nodes
    key = edges[:, 0] * n + edges[:, 1]
    rev = edges[:, 1] * n + edges[:, 0]
    single = ~np.isin(key, rev)
    loop = mesh.boundary_edges()
    loop_key = np.sort(loop[:, 0] * n + loop[:, 1])
    if not np.array_equal(np.sort(key[single]), loop_key):
        raise MeshError(
            "mesh boundary loop does not match the triangles' free edges (a boundary edge "
            "of a non-convex polygon was not a Delaunay edge: refine h_min near it)"
        )
