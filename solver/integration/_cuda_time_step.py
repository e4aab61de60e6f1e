"""The stable-step bound of a simulation on the CUDA device: the CPU's
:meth:`~labquake.solver.integration.dynamics.Simulation.critical_time_step` (Gershgorin
row sums of the mass-scaled stiffness and damping), the same bits, with no float added
atomically.

The CPU adds, row by row, the finite elements' sums (element by element), the absorbing
layers' and dashpots' damping, then each spring's terms: every active contact (in list
order) and every membrane strip, each along x then y, entry by entry.  On the device:

1. each element writes its six corner sums (:func:`~labquake.solver.continuum._kernels.
   corner_row_totals`, the CPU's function), and each point adds its elements' in element
   order through the static point incidence, then its absorbing terms;
2. each contact and each strip writes its entries (the bodies or points it moves,
   :func:`~labquake.solver.integration._dynamics_kernels._contact_entries` and
   ``_strip_entries``) and each entry's terms along x and y
   (``_gershgorin_vectors``, the CPU's);
3. the terms are listed per owner (counted and placed with integer atomics, then each
   owner's list sorted by its key: spring, direction, entry — the CPU's order), and each
   owner adds them in that order;
4. the largest row sums (a maximum: exact in any order) give the step.
"""

from __future__ import annotations

import math

import numpy as np
from numba import cuda

from ..contact._cuda_kernels import THREADS, Scratch, _blocks, _host, insertion_sort
from ..contact._cuda_rebuild import _scan
from ..continuum._kernels import corner_row_totals, element_rotation
from ._dynamics_kernels import _contact_entries, _gershgorin_vectors, _strip_entries

__all__ = ["DeviceStepBound"]

MAX_ENTRIES = 4  # degrees-of-freedom entries of one spring: two per side
LONG_LIST = 32  # an owner list longer than this is heap-sorted, not insertion-sorted


@cuda.jit
def _fem_corner_sums(tri, dndx, area, lam, mu, corot, point_q, point_invm, n_tri, rec):
    """Each element's six corner sums (corner i, direction a at column 2 i + a)."""
    e = cuda.grid(1)
    if e >= n_tri:
        return
    h_tri = _host(tri)
    h_dndx = _host(dndx)
    c, s = element_rotation(e, h_tri, h_dndx, corot, _host(point_q))
    for i in range(3):
        t0, t1 = corner_row_totals(e, i, c, s, h_tri, h_dndx, _host(area), _host(lam),
                                   _host(mu), _host(point_invm))  # fmt: skip
        rec[e, 2 * i] = t0
        rec[e, 2 * i + 1] = t1


@cuda.jit
def _point_rows(ptr, el, corner, rec, beta, point_invm, point_alpha, point_dashpot, n_points,
                row, row_c):  # fmt: skip
    """Each point's element sums in element order, then its absorbing terms (the host's
    order in ``critical_time_step``)."""
    p = cuda.grid(1)
    if p >= n_points:
        return
    r0 = 0.0
    r1 = 0.0
    c0 = 0.0
    c1 = 0.0
    if point_invm[p] != 0.0:
        for k in range(ptr[p], ptr[p + 1]):
            e = el[k]
            i = corner[k]
            t0 = rec[e, 2 * i]
            t1 = rec[e, 2 * i + 1]
            r0 += t0
            c0 += beta[e] * t0
            r1 += t1
            c1 += beta[e] * t1
    if point_invm[p] > 0.0:
        c0 += point_alpha[p]
        c1 += point_alpha[p]
    c0 += (abs(point_dashpot[p, 0]) + abs(point_dashpot[p, 1])) * point_invm[p]
    c1 += (abs(point_dashpot[p, 1]) + abs(point_dashpot[p, 2])) * point_invm[p]
    row[p, 0] = r0
    row[p, 1] = r1
    row_c[p, 0] = c0
    row_c[p, 1] = c1


@cuda.jit
def _sqrt_invm(body_invm, point_invm, n_bodies, n_points, sq_body, sq_point):
    o = cuda.grid(1)
    if o < n_bodies:
        for d in range(3):
            sq_body[o, d] = math.sqrt(body_invm[o, d])
    elif o < n_bodies + n_points:
        p = o - n_bodies
        sq_point[p] = math.sqrt(point_invm[p])


@cuda.jit
def _spring_terms(
    body_q, vert_body, vert_point, vert_pos, vert_invm, node_pos, node_invm, node_w,
    node_seg, node_xi, seg_a, seg_b, c_node, c_seg, c_t, c_lost, c_law, c_w, c_shift,
    n_contacts, law, spring_a, spring_b, spring_l0, spring_ea, n_springs, sq_body, sq_point,
    n_bodies, owner, n_ent_out, term_k, term_c, damped,
):  # fmt: skip
    """Each contact's (then each strip's) entries: their owners (a body, or n_bodies + a
    point) and their stiffness and damping terms by direction and degree of freedom."""
    r = cuda.grid(1)
    if r >= n_contacts + n_springs:
        return
    ent_kind = cuda.local.array(MAX_ENTRIES, np.int64)
    ent_idx = cuda.local.array(MAX_ENTRIES, np.int64)
    ent_w = cuda.local.array(MAX_ENTRIES, np.float64)
    ent_rx = cuda.local.array(MAX_ENTRIES, np.float64)
    ent_ry = cuda.local.array(MAX_ENTRIES, np.float64)
    g = cuda.local.array((MAX_ENTRIES, 3), np.float64)
    h_body_q = _host(body_q)
    h_vert_body = _host(vert_body)
    h_vert_point = _host(vert_point)
    h_vert_pos = _host(vert_pos)
    c = 0.0
    if r < n_contacts:
        if c_law[r] == 0 and c_lost[r] != 0:
            n_ent_out[r] = 0
            return
        n_ent, kw, c = _contact_entries(
            r, h_body_q, h_vert_body, h_vert_point, h_vert_pos, _host(vert_invm),
            _host(node_pos), _host(node_invm), _host(node_w), _host(node_seg),
            _host(node_xi), _host(seg_a), _host(seg_b), _host(c_node), _host(c_seg),
            _host(c_t), _host(c_law), _host(c_w), _host(c_shift), _host(law), ent_kind,
            ent_idx, ent_w, ent_rx, ent_ry,
        )  # fmt: skip
    else:
        n_ent, kw = _strip_entries(
            r - n_contacts, _host(spring_a), _host(spring_b), _host(spring_l0),
            _host(spring_ea), h_body_q, h_vert_body, h_vert_point, h_vert_pos, ent_kind,
            ent_idx, ent_w, ent_rx, ent_ry,
        )  # fmt: skip
    damped[r] = 1 if c > 0.0 else 0
    n_ent_out[r] = n_ent
    for e in range(n_ent):
        owner[r, e] = ent_idx[e] if ent_kind[e] == 0 else n_bodies + ent_idx[e]
    h_sq_body = _host(sq_body)
    h_sq_point = _host(sq_point)
    for direction in range(2):
        norm1 = _gershgorin_vectors(direction, n_ent, ent_kind, ent_idx, ent_w, ent_rx,
                                    ent_ry, h_sq_body, h_sq_point, g)  # fmt: skip
        for e in range(n_ent):
            for d in range(3):
                term_k[r, direction, e, d] = kw * abs(g[e, d]) * norm1
                term_c[r, direction, e, d] = c * abs(g[e, d]) * norm1


@cuda.jit
def _count_terms(owner, n_ent, n_rec, count, place, ptr, fill, keys):
    """Per spring: count its terms per owner (``place`` False) or place their keys
    ((spring * 2 + direction) * MAX_ENTRIES + entry) in the owners' lists."""
    r = cuda.grid(1)
    if r >= n_rec:
        return
    for direction in range(2):
        for e in range(n_ent[r]):
            o = owner[r, e]
            if place:
                key = (r * 2 + direction) * MAX_ENTRIES + e
                keys[ptr[o] + cuda.atomic.add(fill, o, 1)] = key
            else:
                cuda.atomic.add(count, o, 1)


@cuda.jit(device=True)
def _sift(keys, lo, start, end):
    root = start
    while 2 * root + 1 <= end:
        child = 2 * root + 1
        if child + 1 <= end and keys[lo + child] < keys[lo + child + 1]:
            child += 1
        if keys[lo + root] < keys[lo + child]:
            keys[lo + root], keys[lo + child] = keys[lo + child], keys[lo + root]
            root = child
        else:
            return


@cuda.jit
def _sort_lists(ptr, n_owners, keys):
    """Each owner's list sorted in place: insertion sort for a short one, heap sort for
    one longer than LONG_LIST (a rigid plate can hold thousands of terms)."""
    o = cuda.grid(1)
    if o >= n_owners:
        return
    lo = ptr[o]
    n = ptr[o + 1] - lo
    if n <= LONG_LIST:
        insertion_sort(keys, lo, lo + n)
        return
    for start in range((n - 2) // 2, -1, -1):
        _sift(keys, lo, start, n - 1)
    for end in range(n - 1, 0, -1):
        keys[lo], keys[lo + end] = keys[lo + end], keys[lo]
        _sift(keys, lo, 0, end - 1)


@cuda.jit
def _owner_rows(ptr, keys, term_k, term_c, damped, n_contacts, n_bodies, n_owners,
                row_body, rowc_body, row_point, rowc_point):  # fmt: skip
    """Each owner adds its terms in key order (the CPU's), bodies over 3 degrees of
    freedom, points over 2; the strips' have no damping term."""
    o = cuda.grid(1)
    if o >= n_owners:
        return
    nd = 3 if o < n_bodies else 2
    for k in range(ptr[o], ptr[o + 1]):
        key = keys[k]
        e = key % MAX_ENTRIES
        rd = key // MAX_ENTRIES
        direction = rd % 2
        r = rd // 2
        with_c = r < n_contacts and damped[r] != 0
        for d in range(nd):
            if o < n_bodies:
                row_body[o, d] += term_k[r, direction, e, d]
                if with_c:
                    rowc_body[o, d] += term_c[r, direction, e, d]
            else:
                row_point[o - n_bodies, d] += term_k[r, direction, e, d]
                if with_c:
                    rowc_point[o - n_bodies, d] += term_c[r, direction, e, d]


@cuda.jit
def _row_max(row_body, rowc_body, row_point, rowc_point, n_bodies, n_points, out):
    """The largest stiffness and damping row sums of each block of rows."""
    k = cuda.grid(1)
    lo = k * 256
    if lo >= n_bodies + n_points:
        return
    lam = 0.0
    lam_c = 0.0
    for o in range(lo, min(lo + 256, n_bodies + n_points)):
        if o < n_bodies:
            for d in range(3):
                lam = max(lam, row_body[o, d])
                lam_c = max(lam_c, rowc_body[o, d])
        else:
            for d in range(2):
                lam = max(lam, row_point[o - n_bodies, d])
                lam_c = max(lam_c, rowc_point[o - n_bodies, d])
    out[k, 0] = lam
    out[k, 1] = lam_c


@cuda.jit
def _zero_rows(row_body, rowc_body, n_bodies):
    b = cuda.grid(1)
    if b < n_bodies:
        for d in range(3):
            row_body[b, d] = 0.0
            rowc_body[b, d] = 0.0


class DeviceStepBound:
    """:meth:`~labquake.solver.integration.dynamics.Simulation.critical_time_step` of the
    device state (see the module), for a :class:`~labquake.solver.integration.
    _cuda_kernels.DeviceForces` (its fixed arrays and vertex and node buffers)."""

    def __init__(self, forces):
        self.f = forces
        sim = forces.sim
        m = sim.model
        up = cuda.to_device
        self.node_seg = up(np.ascontiguousarray(m.node_seg))
        self._s = {}
        self._tiles = Scratch()  # the long prefix sums' tile totals

    def _array(self, name, shape, dtype=np.float64):
        a = self._s.get(name)
        if a is None or a.shape[0] < shape[0]:
            a = self._s[name] = cuda.device_array((max(int(1.25 * shape[0]), 1), *shape[1:]),
                                                  dtype)  # fmt: skip
        return a

    def gershgorin(self, state, hist, law) -> float:
        """The Gershgorin bound of the step [s] (``inf`` without springs) for the device
        state, the list ``hist`` (a :class:`~labquake.solver.contact._cuda_rebuild.
        DeviceHistory`) and the law table ``law`` (device)."""
        f = self.f
        x = f.fixed
        sim = f.sim
        m = sim.model
        nb, n_p = f.n_bodies, f.n_points
        s = state
        # 1. the elements' and absorbing layers' rows
        row_point = self._array("row_point", (n_p, 2))
        rowc_point = self._array("rowc_point", (n_p, 2))
        n_tri = m.tri.shape[0]
        rec = self._array("fem", (max(n_tri, 1), 6))
        if n_tri:
            _fem_corner_sums[_blocks(n_tri), THREADS](
                x["tri"], x["tri_dndx"], x["tri_area"], x["tri_lam"], x["tri_mu"],
                bool(m.corotational), s["point_q"], s["point_invm"], n_tri, rec,
            )  # fmt: skip
        _point_rows[_blocks(n_p), THREADS](
            *f.fem_inc, rec, x["tri_beta"], s["point_invm"], x["point_alpha"],
            x["point_dashpot"], n_p, row_point, rowc_point,
        )  # fmt: skip
        row_body = self._array("row_body", (nb, 3))
        rowc_body = self._array("rowc_body", (nb, 3))
        _zero_rows[_blocks(nb), THREADS](row_body, rowc_body, nb)
        sq_body = self._array("sq_body", (nb, 3))
        sq_point = self._array("sq_point", (n_p,))
        _sqrt_invm[_blocks(nb + n_p), THREADS](s["body_invm"], s["point_invm"], nb, n_p,
                                               sq_body, sq_point)  # fmt: skip
        # 2. the springs' terms
        n_c = hist.n
        n_springs = m.spring_a.shape[0]
        n_rec = n_c + n_springs
        owner = self._array("owner", (max(n_rec, 1), MAX_ENTRIES), np.int64)
        n_ent = self._array("n_ent", (max(n_rec, 1),), np.int64)
        term_k = self._array("term_k", (max(n_rec, 1), 2, MAX_ENTRIES, 3))
        term_c = self._array("term_c", (max(n_rec, 1), 2, MAX_ENTRIES, 3))
        damped = self._array("damped", (max(n_rec, 1),), np.uint8)
        c = hist
        if n_rec:
            _spring_terms[_blocks(n_rec), THREADS](
                s["body_q"], x["vert_body"], x["vert_point"], f.vert_pos, f.vert_invm,
                f.node_pos, f.node_invm, x["node_w"], self.node_seg, x["node_xi"], x["seg_a"],
                x["seg_b"], c.field("node"), c.field("seg"), c.field("t"), c.field("lost"),
                c.field("law"), c.field("w"), c.field("shift"), n_c, law, x["spring_a"],
                x["spring_b"], x["spring_l0"], x["spring_ea"], n_springs, sq_body, sq_point,
                nb, owner, n_ent, term_k, term_c, damped,
            )  # fmt: skip
        # 3. per owner, in the CPU's order
        n_own = nb + n_p
        count = self._array("count", (n_own,), np.int64)
        count[:n_own].copy_to_device(np.zeros(n_own, np.int64))
        ptr = self._array("ptr", (n_own + 1,), np.int64)
        fill = self._array("fill", (n_own,), np.int64)
        _count_terms[_blocks(n_rec), THREADS](owner, n_ent, n_rec, count, False, ptr, fill,
                                              count)  # fmt: skip
        _scan(count, n_own, ptr, fill, self._tiles)
        n_terms = int(ptr[n_own : n_own + 1].copy_to_host()[0])
        keys = self._array("keys", (max(n_terms, 1),), np.int64)
        _count_terms[_blocks(n_rec), THREADS](owner, n_ent, n_rec, count, True, ptr, fill,
                                              keys)  # fmt: skip
        _sort_lists[_blocks(n_own), THREADS](ptr, n_own, keys)
        _owner_rows[_blocks(n_own), THREADS](ptr, keys, term_k, term_c, damped, n_c, nb,
                                             n_own, row_body, rowc_body, row_point,
                                             rowc_point)  # fmt: skip
        # 4. the largest rows
        n_blk = max((n_own + 255) // 256, 1)
        out = self._array("max", (n_blk, 2))
        _row_max[_blocks(n_blk), THREADS](row_body, rowc_body, row_point, rowc_point, nb, n_p,
                                          out)  # fmt: skip
        lam, lam_c = out[:n_blk].copy_to_host().max(axis=0)
        lam, lam_c = float(lam), float(lam_c)
        if lam == 0.0:
            return math.inf
        return (math.sqrt(4.0 * lam + lam_c * lam_c) - lam_c) / lam
