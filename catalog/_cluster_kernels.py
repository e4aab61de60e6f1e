"""Numba kernels of :mod:`labquake.catalog.cluster` (arrays and scalars in, arrays out).

The nearest-neighbour search finds, for every event ``j`` (events sorted by time), the
strictly earlier event ``i`` that minimises

.. math::

    \\log_{10}\\eta_{ij} = \\log_{10}(t_j - t_i) + d_f \\log_{10} \\max(r_{ij}, r_{min})
                         - b\\, m_i ,

with :math:`r_{ij}` the distance from the child's hypocentre ``x[j]`` to the parent's
source interval ``[lo[i], hi[i]]`` (a point for the hypocentre distance, the rupture for
the rupture-edge distance).  Every kernel evaluates this expression in exactly this order,
so the pruning bounds below are exact lower bounds in floating point too (IEEE rounding is
monotone) and the fast kernel returns bit-for-bit the parent of the brute-force search.

The fast search is a binary tree over groups of events sorted along the fault
(equal-count leaves).  Every node keeps the spatial hull of its events and, of the events
inserted so far (all earlier than the current child), the latest time and the largest
magnitude; leaves keep their events in time order with a running maximum of the
magnitude.  A node whose bound ``log10(t_j - t_last) + d_f log10(max(dist, r_min))
- b m_max`` exceeds the best value found is skipped; a leaf is scanned from its latest
event backwards and left as soon as the same bound with the running maximum exceeds the
best.  Memory is O(N); time is close to O(N log N) for catalogues that are not all at one
place and one instant.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def _distance(x, lo, hi, r_min):
    """Distance from ``x`` to the interval ``[lo, hi]``, floored at ``r_min``."""
    r = lo - x
    if x - hi > r:
        r = x - hi
    if r < 0.0:
        r = 0.0
    if r < r_min:
        r = r_min
    return r


@njit(cache=True)
def _log_eta(dt, r, m, df, b):
    return math.log10(dt) + df * math.log10(r) - b * m


@njit(cache=True)
def nearest_neighbour_brute(t, x, lo, hi, m, df, b, r_min):
    """O(N²) reference: parent index (-1 for none) and log10 η of each event.

    Parameters
    ----------
    t : ndarray of shape (n,)
        Event times [s], non-decreasing.
    x : ndarray of shape (n,)
        Child positions (hypocentres) [m].
    lo, hi : ndarray of shape (n,)
        Parent source intervals [m] (``lo == hi == x`` for the hypocentre distance).
    m : ndarray of shape (n,)
        Magnitudes.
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
            le = _log_eta(dt, _distance(x[j], lo[i], hi[i], r_min), m[i], df, b)
            if le < best or (le == best and best_i < 0):
                best = le
                best_i = i
        parent[j] = best_i
        log_eta[j] = best
    return parent, log_eta


@njit(cache=True)
def build_tree(lo, hi, leaf_size):
    """Group events into equal-count leaves along the fault and build the node hulls.

    Returns
    -------
    leaf_of : ndarray of int64, shape (n,)
        Leaf index of each event.
    leaf_start : ndarray of int64, shape (n_leaves + 1,)
        CSR offsets into ``leaf_events``.
    leaf_events : ndarray of int64, shape (n,)
        Event indices, grouped by leaf, increasing (time order) inside a leaf.
    node_lo, node_hi : ndarray of float64, shape (2 * n_pad,)
        Spatial hull of every node of the implicit binary tree (root 1, leaves at
        ``n_pad .. n_pad + n_leaves - 1``).
    n_pad : int
        Number of leaf slots (a power of two).
    """
    n = lo.shape[0]
    centre = 0.5 * (lo + hi)
    order = np.argsort(centre, kind="mergesort")
    n_leaves = max(1, (n + leaf_size - 1) // leaf_size)
    leaf_of = np.empty(n, np.int64)
    for k in range(n):
        leaf_of[order[k]] = k // leaf_size
    counts = np.zeros(n_leaves + 1, np.int64)
    for i in range(n):
        counts[leaf_of[i] + 1] += 1
    leaf_start = np.cumsum(counts)
    fill = leaf_start[:-1].copy()
    leaf_events = np.empty(n, np.int64)
    for i in range(n):  # increasing i, so each leaf is in time order
        L = leaf_of[i]
        leaf_events[fill[L]] = i
        fill[L] += 1
    n_pad = 1
    while n_pad < n_leaves:
        n_pad *= 2
    node_lo = np.full(2 * n_pad, np.inf)
    node_hi = np.full(2 * n_pad, -np.inf)
    for i in range(n):
        node = n_pad + leaf_of[i]
        if lo[i] < node_lo[node]:
            node_lo[node] = lo[i]
        if hi[i] > node_hi[node]:
            node_hi[node] = hi[i]
    for node in range(n_pad - 1, 0, -1):
        node_lo[node] = min(node_lo[2 * node], node_lo[2 * node + 1])
        node_hi[node] = max(node_hi[2 * node], node_hi[2 * node + 1])
    return leaf_of, leaf_start, leaf_events, node_lo, node_hi, n_pad


@njit(cache=True)
def nearest_neighbour_tree(t, x, lo, hi, m, df, b, r_min, leaf_size):
    """Same result as :func:`nearest_neighbour_brute`, in O(N) memory and ~O(N log N) time.

    Ties (equal log10 η) go to the smallest index, as in the brute-force search.
    """
    n = t.shape[0]
    parent = np.full(n, -1, np.int64)
    log_eta = np.full(n, np.inf)
    if n == 0:
        return parent, log_eta
    leaf_of, leaf_start, leaf_events, node_lo, node_hi, n_pad = build_tree(lo, hi, leaf_size)
    n_leaves = leaf_start.shape[0] - 1
    # running maximum of the magnitude inside each leaf, in the leaf's time order
    run_max = np.empty(n, np.float64)
    for L in range(n_leaves):
        cur = -np.inf
        for k in range(leaf_start[L], leaf_start[L + 1]):
            if m[leaf_events[k]] > cur:
                cur = m[leaf_events[k]]
            run_max[k] = cur
    node_tlast = np.full(2 * n_pad, -np.inf)
    node_mmax = np.full(2 * n_pad, -np.inf)
    inserted = np.zeros(n_leaves, np.int64)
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
        xj = x[j]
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
            rr = _distance(xj, node_lo[node], node_hi[node], r_min)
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
                    le = _log_eta(dt, _distance(xj, lo[i], hi[i], r_min), m[i], df, b)
                    if le < best or (le == best and (best_i < 0 or i < best_i)):
                        best = le
                        best_i = i
                continue
            # visit the nearer child first: it usually lowers `best` the most
            left = 2 * node
            right = left + 1
            d_left = _distance(xj, node_lo[left], node_hi[left], 0.0)
            d_right = _distance(xj, node_lo[right], node_hi[right], 0.0)
            if d_left <= d_right:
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
def union_roots(parent, linked):
    """Root of each event's tree when only the links with ``linked[j]`` are kept.

    ``parent[j] < j`` for every linked event (parents are earlier), so one forward pass
    suffices.
    """
    n = parent.shape[0]
    root = np.arange(n)
    for j in range(n):
        if linked[j] and parent[j] >= 0:
            root[j] = root[parent[j]]
    return root


@njit(cache=True)
def window_families(t, x, lo, hi, m, order, t_after, t_before, space, r_min):
    """Magnitude-dependent space–time windows (Gardner–Knopoff style).

    Events are visited in ``order`` (decreasing magnitude); each event not yet assigned
    starts a family and takes every unassigned event with ``t_m - t_before[k] <= t <=
    t_m + t_after[k]`` and distance to its source ``<= space[k]``.

    Parameters
    ----------
    t : ndarray of shape (n,)
        Times [s], non-decreasing.
    x : ndarray of shape (n,)
        Child positions [m].
    lo, hi : ndarray of shape (n,)
        Source intervals [m] of the candidate mainshocks.
    m : ndarray of shape (n,)
        Magnitudes (unused here but kept for symmetry with the reference).
    order : ndarray of int64, shape (n,)
        Visiting order.
    t_after, t_before, space : ndarray of shape (n,)
        Windows of each event as a mainshock [s, s, m].
    r_min : float
        Distance floor [m].

    Returns
    -------
    head : ndarray of int64, shape (n,)
        Index of the family head (mainshock) of each event.
    """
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
            if _distance(x[i], lo[c], hi[c], r_min) <= space[c]:
                head[i] = c
    return head
