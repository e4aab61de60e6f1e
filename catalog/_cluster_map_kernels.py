"""Nearest-neighbour kernels of :mod:`labquake.catalog.cluster` in map coordinates.

Events are given by latitude φ and longitude λ [rad] (``cos φ`` precomputed) and, for the
hypocentral distance, by their distance from the Earth's centre ``rad = R - depth`` [m],
on a sphere of radius ``R =`` :data:`EARTH_RADIUS`.  With the haversine

.. math::

    h_{ij} = \\sin^2\\frac{\\varphi_j - \\varphi_i}{2}
           + \\cos\\varphi_i \\cos\\varphi_j \\sin^2\\frac{\\lambda_j - \\lambda_i}{2}
           \\quad (= \\sin^2(\\Delta\\sigma_{ij} / 2),\\ \\Delta\\sigma \\text{ the central angle}),

the distances [m] are

- epicentral (great circle): :math:`r_{ij} = 2 R \\arcsin \\sqrt{h_{ij}}`;
- hypocentral (straight line through the Earth between the two hypocentres):
  :math:`r_{ij} = \\sqrt{(\\rho_i - \\rho_j)^2 + 4 \\rho_i \\rho_j h_{ij}}`,
  :math:`\\rho = R - \\text{depth}`, which is exactly
  :math:`\\sqrt{\\rho_i^2 + \\rho_j^2 - 2 \\rho_i \\rho_j \\cos\\Delta\\sigma}` (law of
  cosines) written without the cancellation of ``1 - cos`` at small angles.

The proximity is that of :mod:`labquake.catalog._cluster_kernels`,
``log10 η = log10(t_j - t_i) + d_f log10(max(r_ij, r_min)) - b m_i``, evaluated in the
same order of operations.

The fast search (:func:`nearest_neighbour_map_tree`) is a k-d tree over the events'
Cartesian positions (on the sphere of radius R for the epicentral distance, at radius
ρ for the hypocentral one): equal-count halves split along the widest axis, down to
leaves of at most ``leaf_size`` events.  Every node keeps its bounding box and, of the
events inserted so far (all earlier than the current child), the latest time and the
largest magnitude, as the 1-D tree does.  The straight-line distance from the child to a
box is a lower bound of the hypocentral distance to every event inside, and
``2 R arcsin(d / 2R)`` one of the great-circle distance (the arc is longer than its
chord).  Because the box distance is computed from Cartesian coordinates and the pair
distance from angles, the two round differently; the bound is lowered by 1e-6 m plus
1e-12 of itself, far more than the rounding of either (about 1e-8 m at R = 6371 km), so
it stays a lower bound in floating point and the tree returns bit for bit the parents
and log10 η of :func:`nearest_neighbour_map_brute` (same pair function, same tie rule:
the smallest index).  :func:`nearest_neighbour_map_reference` is the same search in plain
Python from degrees (the slow, independent reference of the tests).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from ._cluster_kernels import _log_eta

EARTH_RADIUS = 6_371_000.0
"""Radius of the spherical Earth of the map distances [m] (the mean radius, IUGG)."""

_BOUND_ABS = 1e-6  # [m] slack of the box lower bound (see the module docstring)
_BOUND_REL = 1e-12


@njit(cache=True)
def _haversine(lat_i, cos_i, lon_i, lat_j, cos_j, lon_j):
    """sin²(Δσ/2) of two points (angles in radians), clipped to [0, 1]."""
    s_lat = math.sin(0.5 * (lat_j - lat_i))
    s_lon = math.sin(0.5 * (lon_j - lon_i))
    h = s_lat * s_lat + cos_i * cos_j * s_lon * s_lon
    if h < 0.0:
        h = 0.0
    if h > 1.0:
        h = 1.0
    return h


@njit(cache=True)
def _pair_distance(i, j, lat, coslat, lon, rad, hypocentral):
    """Distance [m] between events ``i`` and ``j`` (not floored)."""
    h = _haversine(lat[i], coslat[i], lon[i], lat[j], coslat[j], lon[j])
    if hypocentral:
        dz = rad[i] - rad[j]
        return math.sqrt(dz * dz + 4.0 * rad[i] * rad[j] * h)
    return 2.0 * EARTH_RADIUS * math.asin(math.sqrt(h))


@njit(cache=True)
def cartesian(lat, coslat, lon, rad, hypocentral):
    """Cartesian positions [m], shape (n, 3): on the sphere of radius R (epicentral) or at
    radius ``rad`` (hypocentral)."""
    n = lat.shape[0]
    xyz = np.empty((n, 3), np.float64)
    for i in range(n):
        r = rad[i] if hypocentral else EARTH_RADIUS
        xyz[i, 0] = r * coslat[i] * math.cos(lon[i])
        xyz[i, 1] = r * coslat[i] * math.sin(lon[i])
        xyz[i, 2] = r * math.sin(lat[i])
    return xyz


@njit(cache=True)
def nearest_neighbour_map_brute(t, lat, coslat, lon, rad, m, hypocentral, df, b, r_min):
    """O(N²) search: parent index (-1 for none) and log10 η of each event.

    Parameters
    ----------
    t : ndarray of shape (n,)
        Event times [s], non-decreasing.
    lat, coslat, lon : ndarray of shape (n,)
        Latitude [rad], its cosine, longitude [rad].
    rad : ndarray of shape (n,)
        Distance from the Earth's centre [m] (``R - depth``; unused for the epicentral
        distance).
    m : ndarray of shape (n,)
        Magnitudes.
    hypocentral : bool
        Hypocentral (straight-line) instead of epicentral (great-circle) distance.
    df, b, r_min : float
        Fractal dimension, b-value and distance floor [m].

    Returns
    -------
    parent : ndarray of int64, shape (n,)
    log_eta : ndarray of float64, shape (n,)  (inf where there is no parent)
    """
    n = t.shape[0]
    parent = np.full(n, -1, np.int64)
    log_eta = np.full(n, np.inf)
    for j in range(n):
        best = np.inf
        best_i = -1
        for i in range(n):
            dt = t[j] - t[i]
            if not dt > 0.0:
                continue
            r = _pair_distance(i, j, lat, coslat, lon, rad, hypocentral)
            if r < r_min:
                r = r_min
            le = _log_eta(dt, r, m[i], df, b)
            if le < best or (le == best and best_i < 0):
                best = le
                best_i = i
        parent[j] = best_i
        log_eta[j] = best
    return parent, log_eta


@njit(cache=True)
def build_kdtree(xyz, leaf_size):
    """Equal-count k-d tree over the rows of ``xyz``, split along the widest axis.

    Returns
    -------
    leaf_of : ndarray of int64, shape (n,)
        Leaf of each event.
    leaf_start : ndarray of int64, shape (n_pad + 1,)
        CSR offsets into ``leaf_events``.
    leaf_events : ndarray of int64, shape (n,)
        Event indices grouped by leaf, increasing (time order) inside a leaf.
    box_lo, box_hi : ndarray of float64, shape (2 * n_pad, 3)
        Bounding box of every node of the implicit binary tree (root 1, leaves at
        ``n_pad .. 2 n_pad - 1``; an empty node has lo = +inf, hi = -inf).
    n_pad : int
        Number of leaves (a power of two).
    """
    n = xyz.shape[0]
    n_leaves = max(1, (n + leaf_size - 1) // leaf_size)
    n_pad = 1
    while n_pad < n_leaves:
        n_pad *= 2
    perm = np.arange(n)
    seg_lo = np.zeros(2 * n_pad, np.int64)
    seg_hi = np.zeros(2 * n_pad, np.int64)
    seg_hi[1] = n
    for node in range(1, n_pad):  # parents before children
        s = seg_lo[node]
        e = seg_hi[node]
        if e - s > 1:
            axis = 0
            widest = -1.0
            for a in range(3):
                lo = np.inf
                hi = -np.inf
                for k in range(s, e):
                    v = xyz[perm[k], a]
                    if v < lo:
                        lo = v
                    if v > hi:
                        hi = v
                if hi - lo > widest:
                    widest = hi - lo
                    axis = a
            seg = perm[s:e].copy()
            key = np.empty(e - s, np.float64)
            for k in range(e - s):
                key[k] = xyz[seg[k], axis]
            o = np.argsort(key, kind="mergesort")
            for k in range(e - s):
                perm[s + k] = seg[o[k]]
        mid = s + (e - s) // 2
        seg_lo[2 * node] = s
        seg_hi[2 * node] = mid
        seg_lo[2 * node + 1] = mid
        seg_hi[2 * node + 1] = e
    leaf_of = np.empty(n, np.int64)
    for L in range(n_pad):
        for k in range(seg_lo[n_pad + L], seg_hi[n_pad + L]):
            leaf_of[perm[k]] = L
    counts = np.zeros(n_pad + 1, np.int64)
    for i in range(n):
        counts[leaf_of[i] + 1] += 1
    leaf_start = np.cumsum(counts)
    fill = leaf_start[:-1].copy()
    leaf_events = np.empty(n, np.int64)
    for i in range(n):  # increasing i, so each leaf is in time order
        L = leaf_of[i]
        leaf_events[fill[L]] = i
        fill[L] += 1
    box_lo = np.full((2 * n_pad, 3), np.inf)
    box_hi = np.full((2 * n_pad, 3), -np.inf)
    for i in range(n):
        node = n_pad + leaf_of[i]
        for a in range(3):
            if xyz[i, a] < box_lo[node, a]:
                box_lo[node, a] = xyz[i, a]
            if xyz[i, a] > box_hi[node, a]:
                box_hi[node, a] = xyz[i, a]
    for node in range(n_pad - 1, 0, -1):
        for a in range(3):
            box_lo[node, a] = min(box_lo[2 * node, a], box_lo[2 * node + 1, a])
            box_hi[node, a] = max(box_hi[2 * node, a], box_hi[2 * node + 1, a])
    return leaf_of, leaf_start, leaf_events, box_lo, box_hi, n_pad


@njit(cache=True)
def _box_distance(xyz, j, box_lo, box_hi, node):
    """Straight-line distance [m] from event ``j`` to the box of ``node``."""
    s = 0.0
    for a in range(3):
        v = xyz[j, a]
        d = box_lo[node, a] - v
        if v - box_hi[node, a] > d:
            d = v - box_hi[node, a]
        if d > 0.0:
            s += d * d
    return math.sqrt(s)


@njit(cache=True)
def _box_bound(xyz, j, box_lo, box_hi, node, hypocentral, r_min):
    """Lower bound [m] of the (floored) distance from event ``j`` to any event in ``node``."""
    d = _box_distance(xyz, j, box_lo, box_hi, node)
    d = d - _BOUND_ABS - _BOUND_REL * d
    if d < 0.0:
        d = 0.0
    if not hypocentral:
        c = d / (2.0 * EARTH_RADIUS)
        if c > 1.0:
            c = 1.0
        d = 2.0 * EARTH_RADIUS * math.asin(c)
        d = d - _BOUND_REL * d
    if d < r_min:
        d = r_min
    return d


@njit(cache=True)
def nearest_neighbour_map_tree(t, lat, coslat, lon, rad, m, hypocentral, df, b, r_min, leaf_size):
    """Same result as :func:`nearest_neighbour_map_brute`, in O(N) memory and close to
    O(N log N) time for catalogues not all at one place and one instant.

    Ties (equal log10 η) go to the smallest index, as in the brute-force search.
    """
    n = t.shape[0]
    parent = np.full(n, -1, np.int64)
    log_eta = np.full(n, np.inf)
    if n == 0:
        return parent, log_eta
    xyz = cartesian(lat, coslat, lon, rad, hypocentral)
    leaf_of, leaf_start, leaf_events, box_lo, box_hi, n_pad = build_kdtree(xyz, leaf_size)
    run_max = np.empty(n, np.float64)  # running maximum magnitude in each leaf's time order
    for L in range(n_pad):
        cur = -np.inf
        for k in range(leaf_start[L], leaf_start[L + 1]):
            if m[leaf_events[k]] > cur:
                cur = m[leaf_events[k]]
            run_max[k] = cur
    node_tlast = np.full(2 * n_pad, -np.inf)
    node_mmax = np.full(2 * n_pad, -np.inf)
    inserted = np.zeros(n_pad, np.int64)
    stack = np.empty(2 * 64 + 2, np.int64)  # depth-first stack; tree depth <= 63
    n_in = 0
    for j in range(n):
        # insert every event strictly earlier than j (equal times are not parents)
        while n_in < j and t[n_in] < t[j]:
            L = leaf_of[n_in]
            inserted[L] += 1
            node = n_pad + L
            while node >= 1:
                if t[n_in] > node_tlast[node]:
                    node_tlast[node] = t[n_in]
                if m[n_in] > node_mmax[node]:
                    node_mmax[node] = m[n_in]
                node //= 2
            n_in += 1
        if n_in == 0:
            continue
        tj = t[j]
        best = np.inf
        best_i = -1
        top = 0
        stack[top] = 1
        top += 1
        while top > 0:
            top -= 1
            node = stack[top]
            if node_tlast[node] == -np.inf:
                continue
            rr = _box_bound(xyz, j, box_lo, box_hi, node, hypocentral, r_min)
            bound = _log_eta(tj - node_tlast[node], rr, node_mmax[node], df, b)
            if bound > best:
                continue
            if node >= n_pad:
                L = node - n_pad
                k0 = leaf_start[L]
                for k in range(k0 + inserted[L] - 1, k0 - 1, -1):
                    i = leaf_events[k]
                    dt = tj - t[i]
                    if _log_eta(dt, rr, run_max[k], df, b) > best:
                        break
                    r = _pair_distance(i, j, lat, coslat, lon, rad, hypocentral)
                    if r < r_min:
                        r = r_min
                    le = _log_eta(dt, r, m[i], df, b)
                    if le < best or (le == best and (best_i < 0 or i < best_i)):
                        best = le
                        best_i = i
                continue
            left = 2 * node
            right = left + 1
            d_left = _box_distance(xyz, j, box_lo, box_hi, left)
            d_right = _box_distance(xyz, j, box_lo, box_hi, right)
            if d_left <= d_right:  # the nearer child first: it lowers `best` the most
                stack[top] = right
                stack[top + 1] = left
            else:
                stack[top] = left
                stack[top + 1] = right
            top += 2
        parent[j] = best_i
        log_eta[j] = best
    return parent, log_eta


@njit(cache=True)
def window_families_map(t, lat, coslat, lon, rad, hypocentral, order, t_after, t_before, space):
    """Space–time windows (:func:`~labquake.catalog._cluster_kernels.window_families`)
    with the map distance from each event to the candidate mainshock's hypocentre."""
    n = t.shape[0]
    head = np.full(n, -1, np.int64)
    for k in range(n):
        c = order[k]
        if head[c] >= 0:
            continue
        head[c] = c
        a = np.searchsorted(t, t[c] - t_before[c], side="left")
        z = np.searchsorted(t, t[c] + t_after[c], side="right")
        for i in range(a, z):
            if head[i] >= 0:
                continue
            if _pair_distance(c, i, lat, coslat, lon, rad, hypocentral) <= space[c]:
                head[i] = c
    return head


def nearest_neighbour_map_reference(t, latitude, longitude, depth, m, hypocentral, df, b, r_min):
    """Plain-Python O(N²) reference of the map search, from degrees and metres.

    ``t`` non-decreasing [s]; ``latitude``, ``longitude`` [degrees]; ``depth`` [m] below
    sea level (ignored for the epicentral distance); returns ``(parent, log_eta)`` lists
    as :func:`nearest_neighbour_map_brute` does (``-1`` and ``inf`` without parent).
    Slow (pure Python): for tests.
    """
    n = len(t)
    phi = [math.radians(v) for v in latitude]
    lam = [math.radians(v) for v in longitude]
    parent, log_eta = [-1] * n, [math.inf] * n
    for j in range(n):
        best, best_i = math.inf, -1
        for i in range(n):
            dt = t[j] - t[i]
            if not dt > 0.0:
                continue
            h = (
                math.sin((phi[j] - phi[i]) / 2.0) ** 2
                + math.cos(phi[i]) * math.cos(phi[j]) * math.sin((lam[j] - lam[i]) / 2.0) ** 2
            )
            h = min(max(h, 0.0), 1.0)
            if hypocentral:
                ri, rj = EARTH_RADIUS - depth[i], EARTH_RADIUS - depth[j]
                r = math.sqrt((ri - rj) ** 2 + 4.0 * ri * rj * h)
            else:
                r = 2.0 * EARTH_RADIUS * math.asin(math.sqrt(h))
            r = max(r, r_min)
            log_r = math.log10(r) if r > 0.0 else -math.inf
            le = math.log10(dt) + df * log_r - b * m[i]
            if le < best:
                best, best_i = le, i
        parent[j], log_eta[j] = best_i, best
    return parent, log_eta
