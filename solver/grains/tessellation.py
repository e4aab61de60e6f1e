"""Seeded conformal polygonal tessellation of a rectangle (grains of the discrete model).

Physics reference: Section II of the seed paper (Figure 1A–B): intact rock is a conformal
(zero-porosity) collection of polygons.  Here: Lloyd-relaxed Voronoi cells of random seeds
(``scipy.spatial.Voronoi``), clipped to the rectangle exactly by mirroring the seeds across
its four sides, then cleaned of tiny edges and slivers.  Vertices are shared between cells,
so the assembly stays conformal through the clean-up.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import Voronoi

from .polygons import polygon_edges, polygon_properties

__all__ = ["MAX_CELLS", "Tessellation", "generate_tessellation"]

# refuse tessellations beyond this many cells before allocating them (1e7 grains is ~60 GB
# of model and years of computing on one machine)
MAX_CELLS = 10_000_000


@dataclass(frozen=True)
class Tessellation:
    """A conformal polygon assembly filling the rectangle ``[0, width] x [0, height]`` (or,
    ``periodic``, one period of the strip ``0 <= y <= height``).

    Attributes
    ----------
    vertices : ndarray of shape (n_vertices, 2)
        Shared vertex positions [m].
    offsets : ndarray of shape (n_cells + 1,)
        CSR offsets of each cell into ``indices``.
    indices : ndarray of shape (n_corners,)
        Counter-clockwise vertex ids of each cell.
    width, height : float
        Region size [m].
    """

    vertices: np.ndarray
    offsets: np.ndarray
    indices: np.ndarray
    width: float
    height: float
    periodic: bool = False  # periodic along x with period ``width``

    @property
    def n_cells(self) -> int:
        return self.offsets.size - 1

    def cell(self, i: int) -> np.ndarray:
        """Vertex coordinates of cell ``i``, shape (n_i, 2), counter-clockwise."""
        return self.vertices[self.indices[self.offsets[i] : self.offsets[i + 1]]]

    def properties(self):
        """``(area, centroid, polar_moment)`` of every cell (see :func:`polygon_properties`)."""
        return polygon_properties(self.vertices, self.offsets, self.indices)


def _mirrored_voronoi(seeds, width, height, band=None, periodic=False):
    """Voronoi diagram of the seeds and of their mirror images across the four sides.

    The mirrors make every original cell end exactly on the sides.  Only seeds within
    ``band`` of a side are mirrored (all of them when ``band`` is None); the caller checks
    that the cells stay inside the region and retries with all mirrors otherwise.
    ``periodic``: along x the seeds are repeated at ±width instead of mirrored (the cells
    then tile the periodic strip; those at the seam reach past x = 0 or x = width), and the
    repeated seeds are mirrored across y = 0 and y = height with the others.
    """
    if band is None:
        band = np.inf
    x, y = seeds[:, 0], seeds[:, 1]
    if periodic:
        band_x = min(band, width)
        step = np.array([width, 0.0])
        row = [seeds, (seeds + step)[x < band_x], (seeds - step)[width - x < band_x]]
        seeds = np.concatenate(row)
        x, y = seeds[:, 0], seeds[:, 1]
        sides = ()
    else:
        sides = ((x < band, np.stack([-x, y], 1)),
                 (width - x < band, np.stack([2 * width - x, y], 1)))  # fmt: skip
    mirrors = [seeds]
    for near, image in (
        *sides,
        (y < band, np.stack([x, -y], 1)),
        (height - y < band, np.stack([x, 2 * height - y], 1)),
    ):
        mirrors.append(image[near])
    return Voronoi(np.concatenate(mirrors))


def _voronoi_cells(seeds, width, height, periodic=False):
    """Vertices and cells (lists of vertex ids) of the clipped Voronoi tessellation."""
    band = 4.0 * np.sqrt(width * height / seeds.shape[0])
    for b in (band, None):
        vor = _mirrored_voronoi(seeds, width, height, b, periodic)
        try:
            cells = _cells(vor, seeds.shape[0])
        except RuntimeError:
            continue
        v = vor.vertices[np.unique(np.concatenate(cells))]
        tol = 1e-9 * band
        reach = 0.5 * width if periodic else tol  # seam cells reach past the x sides
        inside = (
            (v[:, 0] >= -reach).all()
            and (v[:, 0] <= width + reach).all()
            and (v[:, 1] >= -tol).all()
            and (v[:, 1] <= height + tol).all()
        )
        if inside:
            return vor.vertices, cells
    raise RuntimeError("Voronoi cells leave the region even with all seeds mirrored")


def _cells(vor, n):
    cells = []
    for i in range(n):
        region = vor.regions[vor.point_region[i]]
        if -1 in region or len(region) < 3:
            raise RuntimeError("an inner Voronoi cell is unbounded; mirrored seeds are broken")
        cells.append(list(region))
    return cells


def _lloyd(seeds, width, height, iterations, periodic=False):
    for _ in range(iterations):
        vertices, cells = _voronoi_cells(seeds, width, height, periodic)
        offsets = np.cumsum([0] + [len(c) for c in cells])
        indices = _ccw(vertices, offsets, np.concatenate(cells))
        _, centroid, _ = polygon_properties(vertices, offsets, indices)
        seeds = centroid
        if periodic:
            seeds[:, 0] %= width
    return seeds


def _ccw(vertices, offsets, indices):
    """Reorder each (convex) cell's vertices counter-clockwise around its mean point."""
    counts = np.diff(offsets)
    poly = np.repeat(np.arange(counts.size), counts)
    p = vertices[indices]
    mean = np.stack([np.bincount(poly, p[:, k], counts.size) / counts for k in range(2)], axis=1)
    angle = np.arctan2(p[:, 1] - mean[poly, 1], p[:, 0] - mean[poly, 0])
    return indices[np.lexsort((angle, poly))]


def _snap_to_boundary(vertices, width, height, tol):
    v = vertices.copy()
    for col, value in ((0, 0.0), (0, width), (1, 0.0), (1, height)):
        v[np.abs(v[:, col] - value) < tol, col] = value
    return v


def periodic_twins(vertices, width, tol):
    """Pairs ``(i, j)`` of vertices that are one point of a periodic strip: vertex j at
    vertex i + (width, 0), to ``tol`` [m]."""
    from scipy.spatial import cKDTree

    tree = cKDTree(vertices)
    pairs = tree.query_ball_point(vertices + np.array([width, 0.0]), r=tol)
    return np.array([(i, j) for i, js in enumerate(pairs) for j in js], np.int64).reshape(-1, 2)


def _boundary_code(p, width, height):
    """Bit mask of the sides a point lies on (1 left, 2 right, 4 bottom, 8 top)."""
    return (p[0] == 0.0) | (p[0] == width) << 1 | (p[1] == 0.0) << 2 | (p[1] == height) << 3


def _collapse_short_edges(vertices, cells, min_length, width, height, frozen=()):
    """Merge the two ends of every edge shorter than ``min_length`` (shared ids: conformal).

    Works in passes: each pass finds the short edges with numpy and collapses a set of them
    that share no vertex, shortest first.  Vertices in ``frozen`` (a periodic seam's, whose
    twins the other side of the strip must match) are never moved or merged.
    """
    frozen = {int(v) for v in frozen}
    vertices = vertices.copy()
    while True:
        offsets = np.cumsum([0] + [len(c) for c in cells])
        e = polygon_edges(offsets, np.concatenate(cells))
        length = np.hypot(*(vertices[e[:, 0]] - vertices[e[:, 1]]).T)
        short = np.flatnonzero(length < min_length)
        if short.size == 0:
            return vertices, cells
        cell_size = np.diff(offsets)
        vertex_cells: dict[int, list[int]] = {}
        for a, b, c in e[short]:
            vertex_cells.setdefault(int(a), []).append(int(c))
            vertex_cells.setdefault(int(b), []).append(int(c))
        touched: set[int] = set()
        replace: dict[int, int] = {}
        for k in short[np.argsort(length[short])]:
            a, b, c = map(int, e[k])
            if a in touched or b in touched or a in frozen or b in frozen:
                continue
            ca = _boundary_code(vertices[a], width, height)
            cb = _boundary_code(vertices[b], width, height)
            # never move a corner, never pull a boundary vertex off its side
            corner_a, corner_b = bin(ca).count("1") > 1, bin(cb).count("1") > 1
            if (corner_a and corner_b) or (ca and cb and not (ca & cb)):
                continue
            shared = set(vertex_cells[a]) & set(vertex_cells[b])
            if any(cell_size[j] <= 3 for j in shared | {c}):
                continue
            if corner_a or (ca and not cb):
                new = vertices[a]
            elif corner_b or (cb and not ca):
                new = vertices[b]
            else:
                new = 0.5 * (vertices[a] + vertices[b])
            vertices[a] = new
            replace[b] = a
            touched.update((a, b))
        if not replace:
            return vertices, cells
        cells = [_replace_vertices(c, replace) for c in cells]


def _replace_vertices(cell, replace):
    if not any(v in replace for v in cell):
        return cell
    return _replace_vertex(cell, replace)


def _replace_vertex(cell, replace):
    out = []
    for v in cell:
        v = replace.get(v, v)
        if not out or out[-1] != v:
            out.append(v)
    if len(out) > 1 and out[0] == out[-1]:
        out.pop()
    return out


def _merge_slivers(vertices, cells, min_area):
    """Merge each cell smaller than ``min_area`` into the neighbour across its longest edge."""
    while True:
        offsets = np.cumsum([0] + [len(c) for c in cells])
        area, _, _ = polygon_properties(vertices, offsets, np.concatenate(cells))
        small = np.flatnonzero(area < min_area)
        if small.size == 0:
            return cells
        i = int(small[np.argmin(area[small])])
        e = polygon_edges(offsets, np.concatenate(cells))
        owner = {(int(a), int(b)): int(c) for a, b, c in e}
        ci = cells[i]
        best = None
        for a, b in zip(ci, ci[1:] + ci[:1], strict=True):
            j = owner.get((b, a))
            if j is not None:
                length = np.hypot(*(vertices[a] - vertices[b]))
                if best is None or length > best[0]:
                    best = (length, j, a, b)
        if best is None:
            raise RuntimeError(f"sliver cell {i} has no neighbour to merge into")
        _, j, a, b = best
        cells[j] = _union(ci, cells[j], a, b)
        del cells[i]


def _union(ci, cj, a, b):
    """Union of two CCW cells sharing the edge a->b (in ci) / b->a (in cj)."""
    k = ci.index(b)
    walk_i = ci[k:] + ci[:k]  # b ... a
    m = cj.index(a)
    walk_j = cj[m:] + cj[:m]  # a ... b
    return walk_i[:-1] + walk_j[:-1]


def _spatial_order(centroid, cell_size):
    """Serpentine row-major order of cells of size ``cell_size`` (keeps neighbours close)."""
    ix = np.floor(centroid[:, 0] / cell_size).astype(np.int64)
    iy = np.floor(centroid[:, 1] / cell_size).astype(np.int64)
    ix = np.where(iy % 2 == 0, ix, ix.max() - ix)
    return np.lexsort((centroid[:, 0], ix, iy))


def generate_tessellation(
    width: float,
    height: float,
    grain_size: float,
    seed: int | np.random.Generator = 0,
    *,
    lloyd_iterations: int = 10,
    min_edge_fraction: float = 0.1,
    min_area_fraction: float = 0.1,
    periodic: bool = False,
) -> Tessellation:
    """Seeded conformal Voronoi tessellation of ``[0, width] x [0, height]``.

    Parameters
    ----------
    width, height : float
        Region size [m].
    grain_size : float
        Mean grain size d [m], defined by the mean cell area d²: the number of cells is
        ``round(width * height / d**2)``.
    seed : int or numpy.random.Generator
        Seeds are drawn with ``numpy.random.default_rng(seed)``.
    lloyd_iterations : int
        Lloyd relaxation steps (seeds moved to their cell centroids).
    min_edge_fraction : float
        Edges shorter than this fraction of d are collapsed.
    min_area_fraction : float
        Cells smaller than this fraction of d² are merged into a neighbour.
    periodic : bool
        Periodic along x with period ``width``: the cells are those of the seeds repeated
        at ±width, so they tile the infinite strip by translation; a cell at the seam
        keeps contiguous coordinates and reaches past x = 0 or x = width, and its edges
        there have their twins in the cell across the seam, shifted by the period (the
        vertices of the seam are left out of the short-edge clean-up so that the twins
        stay exact).

    Returns
    -------
    Tessellation
        Cells ordered spatially (serpentine rows of size d), vertices counter-clockwise.
    """
    for name, value in (("width", width), ("height", height), ("grain_size", grain_size)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"{name} is {value!r}; expected a positive length [m]")
    n = round(width * height / grain_size**2)
    if n > MAX_CELLS:
        raise ValueError(
            f"grain_size {grain_size!r} m gives {n:.3g} grains in {width} x {height} m "
            f"(about {n * 6e3 / 2**30:.0f} GiB of model); expected at most {MAX_CELLS:.0e}: "
            "is the grain size in metres?"
        )
    if n < 2:
        raise ValueError(
            f"grain_size {grain_size!r} gives {n} cell(s) in {width} x {height}; expected >= 2"
        )
    if lloyd_iterations < 0:
        raise ValueError(f"lloyd_iterations is {lloyd_iterations!r}; expected >= 0")
    rng = np.random.default_rng(seed)
    seeds = rng.uniform([0.0, 0.0], [width, height], size=(n, 2))
    seeds = _lloyd(seeds, width, height, lloyd_iterations, periodic)
    all_vertices, cells = _voronoi_cells(seeds, width, height, periodic)
    used = np.unique(np.concatenate(cells))
    remap = np.full(all_vertices.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    # (periodic: the x sides are no boundary, nothing snaps or sticks to them)
    side_x = np.nan if periodic else width
    vertices = _snap_to_boundary(all_vertices[used], side_x, height, 1e-9 * grain_size)
    if periodic:
        vertices[:, 0] = all_vertices[used, 0]
    offsets = np.cumsum([0] + [len(c) for c in cells])
    indices = _ccw(vertices, offsets, remap[np.concatenate(cells)])
    cells = [list(map(int, indices[offsets[i] : offsets[i + 1]])) for i in range(n)]
    frozen = ()
    if periodic:
        frozen = np.unique(periodic_twins(vertices, width, 1e-9 * grain_size))
    vertices, cells = _collapse_short_edges(
        vertices, cells, min_edge_fraction * grain_size, side_x, height, frozen
    )
    cells = _merge_slivers(vertices, cells, min_area_fraction * grain_size**2)
    # drop vertices no cell uses any more and order cells in space
    used = np.unique(np.concatenate(cells))
    remap = np.full(vertices.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    vertices = vertices[used]
    offsets = np.cumsum([0] + [len(c) for c in cells])
    indices = remap[np.concatenate(cells)]
    _, centroid, _ = polygon_properties(vertices, offsets, indices)
    order = _spatial_order(centroid, grain_size)
    new_cells = [indices[offsets[i] : offsets[i + 1]] for i in order]
    offsets = np.cumsum([0] + [len(c) for c in new_cells]).astype(np.int64)
    return Tessellation(
        vertices=vertices,
        offsets=offsets,
        indices=np.concatenate(new_cells).astype(np.int64),
        width=float(width),
        height=float(height),
        periodic=bool(periodic),
    )


def check_conformal(tess: Tessellation, tol: float = 0.0) -> None:
    """Raise ``ValueError`` unless every inner edge is shared by exactly two cells in
    opposite directions and every other edge lies on the region boundary (or, periodic,
    has its twin across the seam: the reverse edge shifted by the period, to ``tol`` or
    1e-9 of the mean cell size)."""
    e = polygon_edges(tess.offsets, tess.indices)
    fwd = {(int(a), int(b)) for a, b, _ in e}
    if len(fwd) != e.shape[0]:
        raise ValueError("an edge appears twice in the same direction (overlapping cells)")
    v = tess.vertices
    twin = {}
    if tess.periodic:
        d = np.sqrt(tess.width * tess.height / tess.n_cells)
        for i, j in periodic_twins(v, tess.width, max(tol, 1e-9 * d)):
            twin[int(i)] = int(j)
            twin[int(j)] = int(i)
    for a, b in fwd:
        if (b, a) in fwd:
            continue
        if (twin.get(b, -1), twin.get(a, -1)) in fwd:
            continue
        p, q = v[a], v[b]
        on_side = (
            (abs(p[0]) <= tol and abs(q[0]) <= tol)
            or (abs(p[0] - tess.width) <= tol and abs(q[0] - tess.width) <= tol)
            or (abs(p[1]) <= tol and abs(q[1]) <= tol)
            or (abs(p[1] - tess.height) <= tol and abs(q[1] - tess.height) <= tol)
        )
        if not on_side:
            raise ValueError(f"edge {a}->{b} has no twin and is not on the region boundary")
