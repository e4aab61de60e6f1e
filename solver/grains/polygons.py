r"""Mass properties of polygons stored as a shared-vertex (CSR) assembly.

A polygon assembly is ``vertices`` of shape (n_vertices, 2) [m], and for each polygon the
counter-clockwise vertex ids ``indices[offsets[i]:offsets[i + 1]]``.  Per unit out-of-plane
width, with :math:`c_i = x_i y_{i+1} - x_{i+1} y_i`,

.. math::

    A = \tfrac12 \sum c_i,\quad
    \mathbf{x}_G = \frac{1}{6A} \sum c_i (\mathbf{x}_i + \mathbf{x}_{i+1}),\quad
    J_O = \tfrac1{12} \sum c_i (x_i^2 + x_i x_{i+1} + x_{i+1}^2 + y_i^2 + y_i y_{i+1} + y_{i+1}^2),

and :math:`J_G = J_O - A |\mathbf{x}_G|^2` (computed about a local origin for accuracy).
"""

from __future__ import annotations

import numpy as np

__all__ = ["polygon_edges", "polygon_properties"]


def _rolled(vertices, offsets, indices):
    """Vertex coordinates of each corner and of the next corner of the same polygon."""
    n_poly = offsets.size - 1
    counts = np.diff(offsets)
    poly = np.repeat(np.arange(n_poly), counts)
    pos = np.arange(indices.size)
    nxt = pos + 1
    last = offsets[1:] - 1
    nxt[last] = offsets[:-1]
    return poly, vertices[indices], vertices[indices[nxt]], counts


def polygon_edges(offsets, indices):
    """Directed edges ``(from_vertex, to_vertex, polygon)`` of every polygon, shape (n, 3)."""
    offsets = np.asarray(offsets)
    indices = np.asarray(indices)
    counts = np.diff(offsets)
    poly = np.repeat(np.arange(offsets.size - 1), counts)
    nxt = np.arange(indices.size) + 1
    nxt[offsets[1:] - 1] = offsets[:-1]
    return np.stack([indices, indices[nxt], poly], axis=1)


def polygon_properties(vertices, offsets, indices):
    """Area, centroid and polar second moment of each polygon.

    Parameters
    ----------
    vertices : ndarray of shape (n_vertices, 2)
        Vertex positions [m].
    offsets : ndarray of shape (n_polygons + 1,)
        CSR offsets into ``indices``.
    indices : ndarray of shape (n_corners,)
        Counter-clockwise vertex ids of each polygon.

    Returns
    -------
    area : ndarray of shape (n_polygons,)
        Area [m^2] (positive for counter-clockwise polygons).
    centroid : ndarray of shape (n_polygons, 2)
        Centroid [m].
    polar_moment : ndarray of shape (n_polygons,)
        Polar second moment of area about the centroid [m^4]; multiply by the density for the
        moment of inertia per width [kg m].
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    offsets = np.asarray(offsets, dtype=np.int64)
    indices = np.asarray(indices, dtype=np.int64)
    poly, a, b, _ = _rolled(vertices, offsets, indices)
    n_poly = offsets.size - 1
    # a local origin per polygon (its first vertex) keeps the sums well conditioned
    origin = vertices[indices[offsets[:-1]]]
    a = a - origin[poly]
    b = b - origin[poly]
    c = a[:, 0] * b[:, 1] - b[:, 0] * a[:, 1]
    area = 0.5 * np.bincount(poly, c, n_poly)
    cx = np.bincount(poly, c * (a[:, 0] + b[:, 0]), n_poly) / (6.0 * area)
    cy = np.bincount(poly, c * (a[:, 1] + b[:, 1]), n_poly) / (6.0 * area)
    q = (
        a[:, 0] ** 2
        + a[:, 0] * b[:, 0]
        + b[:, 0] ** 2
        + a[:, 1] ** 2
        + a[:, 1] * b[:, 1]
        + b[:, 1] ** 2
    )
    j_origin = np.bincount(poly, c * q, n_poly) / 12.0
    polar = j_origin - area * (cx**2 + cy**2)
    centroid = np.stack([cx, cy], axis=1) + origin
    return area, centroid, polar
