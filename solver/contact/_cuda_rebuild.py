"""The contact rebuild on the CUDA device: the CPU's
:func:`~labquake.solver.contact.history.rebuild_contacts`, the same list in the same order.

A rebuild every few tens of steps on the host would cost more than the steps between
(the whole list down and up again), so the list lives on the device
(:class:`DeviceHistory`) and is rebuilt there (:class:`DeviceRebuild`), in passes that each
give every thread its own output, with no float added atomically:

1. **cell lists by counting sort**: the vertices' box (a minimum and maximum per block,
   then over the blocks: exact in any order), the CPU's grid (:func:`~labquake.solver.
   contact._kernels.cell_grid`), each segment counted in the cells its grown box overlaps
   (:func:`~labquake.solver.contact._kernels.segment_cells`; integer atomics), an
   exclusive scan, the segments placed, then each cell's short list sorted by segment id
   (the CPU fills them in segment order: the same lists);
2. **candidates**: each node scans its cell (:func:`~labquake.solver.contact._kernels.
   scan_node`, the CPU's function) to count its pairs, a scan gives each node its start,
   and a second scan writes them: the pairs sorted by key (node, body), as on the CPU;
3. **history carried over**: each pair finds its key in the old list by binary search and
   copies the old contact's state, or takes the fresh state
   (:func:`~labquake.solver.contact._kernels.init_fresh_row`); the old contacts matched are
   marked;
4. **lost contacts left out** (``drop_gap``, :func:`~labquake.solver.contact._kernels.
   separation_row`) and **live contacts kept** that the broad phase no longer sees
   (:func:`~labquake.solver.contact.history.live_contacts`): flags, scans, and each row
   written at its rank in the merged list (its index among its own kind plus how many
   keys of the other kind are below its own, by binary search: the two lists are sorted
   and share no key), the CPU's stable merge;
5. the list's node ranges for the force gathers (a binary search per node).

The host reads a few integers per rebuild (the grid's size, the counts that size the
arrays); the arrays grow, never silently truncate, when a count exceeds them.  Under
numba's CUDA simulator the list is the CPU's bit for bit; on a device the scan's distances
and the vertices' positions may differ from the CPU's by the compiler's fused
multiply-adds and by libdevice's ``cos``, ``sin`` and ``hypot`` (an ulp from the C
library's), so that a decision at exactly its threshold (a pair at the margin, a tie
between two segments, a bond's gap at its tolerance) can go the other way; the same on
every run.
"""

from __future__ import annotations

import math

import numpy as np
from numba import cuda

from ..model import KIND_CONTINUUM, KIND_GRAIN, KIND_MEMBRANE, KIND_PLATE
from ._cuda_kernels import (
    THREADS,
    Scratch,
    _blocks,
    _host,
    _sort_segment_lists,
    device_scan,
)
from ._kernels import (
    LAW_CZM,
    LAW_TIE,
    MAX_LOCAL,
    cell_grid,
    init_fresh_row,
    scan_node,
    segment_cells,
    separation_row,
)

__all__ = ["DeviceHistory", "DeviceRebuild"]

BOX_ROWS = 256  # vertices per thread of the box pass

# the history's fields by dtype: rows of three 2-D arrays
INT_FIELDS = ("node", "body", "seg")
FLOAT_FIELDS = ("t", "dn", "dt", "pn", "pt", "damage", "dmax", "slip", "w", "shift")
SMALL_FIELDS = ("lost", "law", "bonded")
_F = {name: k for k, name in enumerate(FLOAT_FIELDS)}
_S = {name: k for k, name in enumerate(SMALL_FIELDS)}
# the force kernels' order (ContactHistory.kernel_arrays)
KERNEL_ORDER = ("node", "body", "seg", "t", "dn", "dt", "pn", "pt", "damage", "dmax", "slip",
                "lost", "law", "w", "shift")  # fmt: skip


class DeviceHistory:
    """A contact list on the device: the fields of a
    :class:`~labquake.solver.contact.history.ContactHistory` as the rows of three arrays
    (``ints`` (3, capacity) int64: node, body, seg; ``floats`` (10, capacity): t, dn, dt,
    pn, pt, damage, dmax, slip, w, shift; ``small`` (3, capacity) uint8: lost, law,
    bonded), entries ``[:n]`` live, sorted by key (node, body)."""

    def __init__(self, capacity: int):
        capacity = max(int(capacity), 1)
        self.ints = cuda.device_array((3, capacity), np.int64)
        self.floats = cuda.device_array((len(FLOAT_FIELDS), capacity), np.float64)
        self.small = cuda.device_array((3, capacity), np.uint8)
        self.n = 0

    @property
    def capacity(self) -> int:
        return self.ints.shape[1]

    def field(self, name: str):
        """One field as a device array view (the whole capacity)."""
        if name in INT_FIELDS:
            return self.ints[INT_FIELDS.index(name)]
        if name in _F:
            return self.floats[_F[name]]
        return self.small[_S[name]]

    def kernel_arrays(self):
        """The fields in the force kernels' order (device views)."""
        return tuple(self.field(name) for name in KERNEL_ORDER)

    @classmethod
    def from_host(cls, hist, capacity: int | None = None) -> DeviceHistory:
        new = cls(max(capacity or hist.capacity, hist.n))
        cap = new.capacity
        for arrays, names in ((new.ints, INT_FIELDS), (new.floats, FLOAT_FIELDS),
                              (new.small, SMALL_FIELDS)):  # fmt: skip
            host = np.zeros(arrays.shape, arrays.dtype)
            for k, name in enumerate(names):
                src = getattr(hist, name)[: hist.n]
                host[k, : src.shape[0]] = src
            arrays.copy_to_device(host)
        new.n = int(hist.n)
        assert new.n <= cap
        return new

    def to_host(self, hist=None):
        """The list as a host :class:`~labquake.solver.contact.history.ContactHistory`
        (``hist``'s arrays filled when it can hold it, else a new one)."""
        from .history import ContactHistory

        if hist is None or hist.capacity < self.n:
            hist = ContactHistory.empty(max(self.capacity, self.n))
        for arrays, names in ((self.ints, INT_FIELDS), (self.floats, FLOAT_FIELDS),
                              (self.small, SMALL_FIELDS)):  # fmt: skip
            host = arrays.copy_to_host()
            for k, name in enumerate(names):
                getattr(hist, name)[: self.n] = host[k, : self.n]
        hist.n = self.n
        return hist


# -- small device helpers ----------------------------------------------------------------
@cuda.jit(device=True)
def _key_below_at(key, ints, idx, n, nb, indexed):
    """How many of the sorted keys ``ints[:, :n]`` (``indexed``: ``ints[:, idx[:n]]``) are
    below ``key`` (a binary search)."""
    lo = 0
    hi = n
    while lo < hi:
        mid = (lo + hi) // 2
        j = idx[mid] if indexed else mid
        if ints[0, j] * nb + ints[1, j] < key:
            lo = mid + 1
        else:
            hi = mid
    return lo


@cuda.jit(device=True)
def _key_below(key, ints, n, nb):
    """How many keys of the sorted list ``ints[:, :n]`` are below ``key``."""
    return _key_below_at(key, ints, ints[0], n, nb, False)


@cuda.jit(device=True)
def _copy_row(src_i, src_f, src_s, i, dst_i, dst_f, dst_s, r):
    for k in range(src_i.shape[0]):
        dst_i[k, r] = src_i[k, i]
    for k in range(src_f.shape[0]):
        dst_f[k, r] = src_f[k, i]
    for k in range(src_s.shape[0]):
        dst_s[k, r] = src_s[k, i]


# -- 1. cell lists -------------------------------------------------------------------------
@cuda.jit
def _box_blocks(vert_pos, n_vert, box):
    k = cuda.grid(1)
    if k * BOX_ROWS < n_vert:
        xmin = np.inf
        ymin = np.inf
        xmax = -np.inf
        ymax = -np.inf
        for v in range(k * BOX_ROWS, min((k + 1) * BOX_ROWS, n_vert)):
            x = vert_pos[v, 0]
            y = vert_pos[v, 1]
            if not (math.isfinite(x) and math.isfinite(y)):
                continue  # (as the CPU's _bin_segments: a blown-up run's vertex)
            xmin = min(xmin, x)
            xmax = max(xmax, x)
            ymin = min(ymin, y)
            ymax = max(ymax, y)
        box[k, 0] = xmin
        box[k, 1] = xmax
        box[k, 2] = ymin
        box[k, 3] = ymax


@cuda.jit
def _grid(box, n_blocks, margin, cell_size, period, grid_f, grid_i):
    """The blocks' box (minima and maxima: exact in any order) and the CPU's grid."""
    if cuda.grid(1) == 0:
        xmin = np.inf
        ymin = np.inf
        xmax = -np.inf
        ymax = -np.inf
        for k in range(n_blocks):
            xmin = min(xmin, box[k, 0])
            xmax = max(xmax, box[k, 1])
            ymin = min(ymin, box[k, 2])
            ymax = max(ymax, box[k, 3])
        x0, y0, nx, ny, cell_x = cell_grid(xmin, xmax, ymin, ymax, margin, cell_size, period)
        grid_f[0] = x0
        grid_f[1] = y0
        grid_f[2] = cell_x
        grid_i[0] = nx
        grid_i[1] = ny


@cuda.jit
def _bin_cells(vert_pos, seg_a, seg_b, n_seg, margin, cell_size, period, grid_f, grid_i,
               cell_ptr, cell_fill, cell_seg, place):  # fmt: skip
    """Per segment: count it in each of its cells (``place`` False) or place it there."""
    s = cuda.grid(1)
    if s >= n_seg:
        return
    nx = grid_i[0]
    i0, i1, j0, j1 = segment_cells(
        s, _host(vert_pos), _host(seg_a), _host(seg_b), margin, cell_size, period,
        grid_f[0], grid_f[1], nx, grid_i[1], grid_f[2],
    )  # fmt: skip
    for j in range(j0, j1 + 1):
        for ii in range(i0, i1 + 1):
            i = ii % nx if period > 0.0 else ii
            c = j * nx + i
            if place:
                cell_seg[cell_ptr[c] + cuda.atomic.add(cell_fill, c, 1)] = s
            else:
                cuda.atomic.add(cell_fill, c, 1)


# -- 2. candidates -------------------------------------------------------------------------
@cuda.jit
def _scan_pairs(
    node_pos, n_nodes, node_body, vert_pos, seg_a, seg_b, seg_body, margin, cell_size,
    period, cell_ptr, cell_seg, grid_f, grid_i, node_start, write, p_ints, p_shift,
):  # fmt: skip
    """Per node: its pair count into ``node_start[n]`` (``write`` False), or its pairs
    written from ``node_start[n]`` on (node, body, segment; periodic shift)."""
    n = cuda.grid(1)
    if n >= n_nodes:
        return
    loc_body = cuda.local.array(MAX_LOCAL, np.int64)
    loc_seg = cuda.local.array(MAX_LOCAL, np.int64)
    loc_dist = cuda.local.array(MAX_LOCAL, np.float64)
    loc_t = cuda.local.array(MAX_LOCAL, np.float64)
    loc_shift = cuda.local.array(MAX_LOCAL, np.float64)
    k = scan_node(
        n, _host(node_pos), _host(node_body), _host(vert_pos), _host(seg_a), _host(seg_b),
        _host(seg_body), margin, cell_size, period, _host(cell_ptr), _host(cell_seg),
        grid_f[0], grid_f[1], grid_i[0], grid_i[1], grid_f[2], loc_body, loc_seg, loc_dist,
        loc_t, loc_shift,
    )  # fmt: skip
    if not write:
        node_start[n] = k
        return
    o = node_start[n]
    for m in range(k):
        p_ints[0, o + m] = n
        p_ints[1, o + m] = loc_body[m]
        p_ints[2, o + m] = loc_seg[m]
        p_shift[o + m] = loc_shift[m]


# -- 3. history carried over ---------------------------------------------------------------
@cuda.jit
def _clear(flags, n):
    j = cuda.grid(1)
    if j < n:
        flags[j] = 0


@cuda.jit
def _carry_over(
    p_ints, p_shift, n_found, nb, old_i, old_f, old_s, n_old, seen, tmp_i, tmp_f, tmp_s,
    node_pos, vert_pos, seg_a, seg_b, node_weight, node_body, body_kind, kinds, d_lim,
    bond_tol, cohesive_share, fresh,
):  # fmt: skip
    """Per pair: the old contact's state where its key is in the old list (marked seen),
    else the fresh state (counted in ``fresh[0]``)."""
    i = cuda.grid(1)
    if i >= n_found:
        return
    key = p_ints[0, i] * nb + p_ints[1, i]
    j = _key_below(key, old_i, n_old, nb)
    if j < n_old and old_i[0, j] * nb + old_i[1, j] == key:
        _copy_row(old_i, old_f, old_s, j, tmp_i, tmp_f, tmp_s, i)
        seen[j] = 1
        return
    cuda.atomic.add(fresh, 0, 1)
    ti = _host(tmp_i)
    tf = _host(tmp_f)
    ts = _host(tmp_s)
    pi = _host(p_ints)
    init_fresh_row(
        i, pi[0], pi[1], pi[2], _host(p_shift), _host(node_pos), _host(vert_pos),
        _host(seg_a), _host(seg_b), _host(node_weight), _host(node_body), _host(body_kind),
        _host(kinds), d_lim, bond_tol, cohesive_share, ti[0], ti[1], ti[2], tf[9], tf[0],
        tf[1], tf[2], tf[3], tf[4], tf[7], tf[6], ts[1], tf[8], tf[5], ts[0], ts[2],
    )  # fmt: skip


# -- 4. drops, retention, merge ------------------------------------------------------------
@cuda.jit
def _flags(
    tmp_i, tmp_f, tmp_s, n_found, convex, drop_gap, node_pos, vert_pos, seg_a, seg_b,
    seg_next, seg_prev, old_i, old_f, old_s, n_old, seen, stay, keep,
):  # fmt: skip
    """``stay[i]``: pair i stays (not a lost cohesive contact on a convex rigid partner
    farther than ``drop_gap``; ``drop_gap`` < 0: none leaves); ``keep[j]``: old contact j,
    unseen by the broad phase, is live (a bond not lost, a tie, a frictional contact in
    compression) and stays."""
    i = cuda.grid(1)
    if i < n_found:
        out = 1
        if (drop_gap >= 0.0 and tmp_s[0, i] == 1 and tmp_s[1, i] == LAW_CZM
                and convex[tmp_i[1, i]]):  # fmt: skip
            ti = _host(tmp_i)
            gap = separation_row(
                i, _host(node_pos), _host(vert_pos), _host(seg_a), _host(seg_b),
                _host(seg_next), _host(seg_prev), ti[0], ti[2], _host(tmp_f)[9],
            )  # fmt: skip
            if gap > drop_gap:
                out = 0
        stay[i] = out
    if i < n_old:
        live = 0
        if seen[i] == 0:
            law = old_s[1, i]
            if law == LAW_CZM:
                live = 1 if old_s[0, i] == 0 else 0
            elif law == LAW_TIE:
                live = 1
            elif old_f[1, i] < 0.0:
                live = 1
        keep[i] = live


@cuda.jit
def _compact_index(flags, ptr, n, idx, other):
    """``idx``: the rows whose flag is set, in order; ``other``: those whose flag is not."""
    i = cuda.grid(1)
    if i < n:
        if flags[i] != 0:
            idx[ptr[i]] = i
        else:
            other[i - ptr[i]] = i


@cuda.jit
def _place(
    tmp_i, tmp_f, tmp_s, stay_idx, n_stay, old_i, old_f, old_s, keep_idx, n_keep, nb,
    new_i, new_f, new_s,
):  # fmt: skip
    """Each staying pair and each kept contact at its rank in the merged list."""
    m = cuda.grid(1)
    if m < n_stay:
        i = stay_idx[m]
        key = tmp_i[0, i] * nb + tmp_i[1, i]
        r = m + _key_below_at(key, old_i, keep_idx, n_keep, nb, True)
        _copy_row(tmp_i, tmp_f, tmp_s, i, new_i, new_f, new_s, r)
    elif m < n_stay + n_keep:
        m -= n_stay
        j = keep_idx[m]
        key = old_i[0, j] * nb + old_i[1, j]
        r = m + _key_below_at(key, tmp_i, stay_idx, n_stay, nb, True)
        _copy_row(old_i, old_f, old_s, j, new_i, new_f, new_s, r)


@cuda.jit
def _count_live_missing(old_i, old_f, old_s, n_old, new_i, n_new, nb, missing):
    """The invariant: every live contact of the old list is in the new one (counted)."""
    j = cuda.grid(1)
    if j >= n_old:
        return
    law = old_s[1, j]
    live = (law == LAW_CZM and old_s[0, j] == 0) or law == LAW_TIE
    live = live or (law != LAW_CZM and law != LAW_TIE and old_f[1, j] < 0.0)
    if live:
        key = old_i[0, j] * nb + old_i[1, j]
        r = _key_below(key, new_i, n_new, nb)
        if r == n_new or new_i[0, r] * nb + new_i[1, r] != key:
            cuda.atomic.add(missing, 0, 1)


@cuda.jit
def _take_dropped(tmp_i, tmp_f, drop_idx, n_drop, d_node, d_seg, d_shift):
    m = cuda.grid(1)
    if m < n_drop:
        i = drop_idx[m]
        d_node[m] = tmp_i[0, i]
        d_seg[m] = tmp_i[2, i]
        d_shift[m] = tmp_f[9, i]


# -- 5. node ranges, bond damage, late drops ---------------------------------------------
@cuda.jit
def _node_ranges(ints, n_contacts, n_nodes, node_ptr):
    """``node_ptr[n]``: the first contact of node n or later (the list is sorted by node)."""
    n = cuda.grid(1)
    if n <= n_nodes:
        lo = 0
        hi = n_contacts
        while lo < hi:
            mid = (lo + hi) // 2
            if ints[0, mid] < n:
                lo = mid + 1
            else:
                hi = mid
        node_ptr[n] = lo


@cuda.jit
def _bond_damage(node_ptr, n_nodes, floats, small, node_damage):
    """Each node's largest bond damage so far, over its bonded contacts (a maximum: the
    same in any order)."""
    n = cuda.grid(1)
    if n < n_nodes:
        d = node_damage[n]
        for i in range(node_ptr[n], node_ptr[n + 1]):
            if small[2, i] == 1:
                d = max(d, floats[5, i])
        node_damage[n] = d


@cuda.jit
def _count_touching(node_pos, vert_pos, seg_a, seg_b, seg_next, seg_prev, d_node, d_seg,
                    d_shift, n_drop, late):  # fmt: skip
    """How many dropped lost contacts may touch now (their bound <= 0)."""
    i = cuda.grid(1)
    if i < n_drop:
        gap = separation_row(
            i, _host(node_pos), _host(vert_pos), _host(seg_a), _host(seg_b), _host(seg_next),
            _host(seg_prev), _host(d_node), _host(d_seg), _host(d_shift),
        )  # fmt: skip
        if gap <= 0.0:
            cuda.atomic.add(late, 0, 1)


def _scan(count, n: int, ptr, fill, scratch) -> None:
    """``ptr[:n + 1]``: the exclusive prefix sum of ``count[:n]``; ``fill[:n]`` zeroed
    (:func:`~labquake.solver.contact._cuda_kernels.device_scan`)."""
    device_scan(count, n, ptr, fill, False, scratch)


def _int_at(a, k: int) -> int:
    return int(a[k : k + 1].copy_to_host()[0])


def _grown(a, size: int, dtype, shape=()):
    """``a`` when it holds ``size`` entries, else a new device array of 1.25 size + 16."""
    if a is not None and a.shape[len(a.shape) - 1] >= size:
        return a
    n = int(1.25 * size) + 16
    return cuda.device_array((*shape, n), dtype)


class DeviceRebuild:
    """The contact rebuild of one model on the device (see the module): the model's fixed
    arrays uploaded once, scratch arrays kept between rebuilds (grown when a count exceeds
    them)."""

    def __init__(self, model, convex, seg_next=None, seg_prev=None):
        up = cuda.to_device
        m = model
        self.nb = int(m.n_bodies)
        self.n_nodes = int(m.node_body.shape[0])
        self.n_seg = int(m.seg_a.shape[0])
        self.period = float(m.period)
        self.grain_size = float(m.grain_size)
        self._model = m  # (for the message of a search grid refused)
        self.fixed = {
            "seg_a": up(m.seg_a), "seg_b": up(m.seg_b), "seg_body": up(m.seg_body),
            "seg_next": up(m.seg_next if seg_next is None else seg_next),
            "seg_prev": up(m.seg_prev if seg_prev is None else seg_prev),
            "node_body": up(m.node_body), "node_weight": up(m.node_weight),
            "body_kind": up(m.body_kind),
            "kinds": up(np.array([KIND_GRAIN, KIND_CONTINUUM, KIND_MEMBRANE, KIND_PLATE],
                                 np.int64)),
            "convex": up(np.asarray(convex, np.bool_)),
        }  # fmt: skip
        self._s = {}  # scratch arrays by name
        self._tiles = Scratch()  # the long prefix sums' tile totals
        self.dropped = None  # (node, seg, shift, n) of the last rebuild's dropped contacts

    def _scratch(self, name, size, dtype, shape=()):
        a = _grown(self._s.get(name), size, dtype, shape)
        self._s[name] = a
        return a

    def rebuild(self, old: DeviceHistory, node_pos, vert_pos, margin, d_lim, *,
                bond_tol=-1.0, cohesive_share=1.0, drop_gap=None, spare=None):  # fmt: skip
        """The new list (``spare`` reused when it can hold it) and a dict of what the
        rebuild did: ``found``, ``new``, ``retained``, ``dropped_lost``, ``dropped_live``
        (the invariant: always 0) and ``cells``."""
        f = self.fixed
        nb = self.nb
        n_nodes = self.n_nodes
        n_seg = self.n_seg
        n_vert = vert_pos.shape[0]
        cell_size = max(margin, _broad_cell() * self.grain_size)
        period = self.period
        # 1. cell lists
        n_box = max((n_vert + BOX_ROWS - 1) // BOX_ROWS, 1)
        box = self._s.get("box")
        if box is None or box.shape[0] < n_box:
            box = self._s["box"] = cuda.device_array((n_box, 4))
        grid_f = self._scratch("grid_f", 3, np.float64)
        grid_i = self._scratch("grid_i", 2, np.int64)
        _box_blocks[_blocks(n_box), THREADS](vert_pos, n_vert, box)
        _grid[1, 1](box, n_box, margin, cell_size, period, grid_f, grid_i)
        nx, ny = (int(x) for x in grid_i[:2].copy_to_host())
        n_cells = nx * ny
        if n_cells > _max_search_cells():  # (a body thrown out: named from the host's copy)
            from .history import check_search_box

            check_search_box(vert_pos.copy_to_host(), self._model, margin, cell_size)
            raise RuntimeError(f"the contact search's grid would have {n_cells:.3g} cells: "
                               "a body thrown out of the sample; lower the scene's "
                               "time_step")  # fmt: skip
        cell_ptr = self._scratch("cell_ptr", n_cells + 1, np.int64)
        cell_fill = self._scratch("cell_fill", n_cells, np.int64)
        cell_fill[:n_cells].copy_to_device(np.zeros(n_cells, np.int64))
        gs = _blocks(n_seg)
        args = (vert_pos, f["seg_a"], f["seg_b"], n_seg, margin, cell_size, period, grid_f,
                grid_i, cell_ptr, cell_fill)  # fmt: skip
        dummy = self._scratch("dummy", 1, np.int64)
        _bin_cells[gs, THREADS](*args, dummy, False)
        count = self._scratch("cell_count", n_cells, np.int64)
        count[:n_cells].copy_to_device(cell_fill[:n_cells])
        _scan(count, n_cells, cell_ptr, cell_fill, self._tiles)
        n_entries = _int_at(cell_ptr, n_cells)
        cell_seg = self._scratch("cell_seg", max(n_entries, 1), np.int64)
        _bin_cells[gs, THREADS](*args, cell_seg, True)
        _sort_segment_lists[_blocks(n_cells), THREADS](cell_ptr, n_cells, cell_seg)
        # 2. candidates
        gn = _blocks(n_nodes)
        node_count = self._scratch("node_count", n_nodes, np.int64)
        node_start = self._scratch("node_start", n_nodes + 1, np.int64)
        node_fill = self._scratch("node_fill", n_nodes, np.int64)
        scan_args = (node_pos, n_nodes, f["node_body"], vert_pos, f["seg_a"], f["seg_b"],
                     f["seg_body"], margin, cell_size, period, cell_ptr, cell_seg, grid_f,
                     grid_i)  # fmt: skip
        p_ints = self._scratch("p_ints", 1, np.int64, (3,))
        p_shift = self._scratch("p_shift", 1, np.float64)
        _scan_pairs[gn, THREADS](*scan_args, node_count, False, p_ints, p_shift)
        _scan(node_count, n_nodes, node_start, node_fill, self._tiles)
        found = _int_at(node_start, n_nodes)
        p_ints = self._scratch("p_ints", max(found, 1), np.int64, (3,))
        p_shift = self._scratch("p_shift", max(found, 1), np.float64)
        _scan_pairs[gn, THREADS](*scan_args, node_start, True, p_ints, p_shift)
        # 3. history carried over
        n_old = old.n
        tmp = self._s.get("tmp")
        if tmp is None or tmp.capacity < found:
            tmp = self._s["tmp"] = DeviceHistory(int(1.25 * found) + 16)
        seen = self._scratch("seen", max(n_old, 1), np.uint8)
        fresh = self._scratch("fresh", 1, np.int64)
        fresh[:1].copy_to_device(np.zeros(1, np.int64))
        g_old = _blocks(n_old)
        _clear[g_old, THREADS](seen, n_old)
        _carry_over[_blocks(found), THREADS](
            p_ints, p_shift, found, nb, old.ints, old.floats, old.small, n_old, seen,
            tmp.ints, tmp.floats, tmp.small, node_pos, vert_pos, f["seg_a"], f["seg_b"],
            f["node_weight"], f["node_body"], f["body_kind"], f["kinds"], d_lim,
            float(bond_tol), float(cohesive_share), fresh,
        )  # fmt: skip
        # 4. drops and retention: flags, scans, the merge
        both = max(found, n_old)
        stay = self._scratch("stay", max(found, 1), np.int64)
        keep = self._scratch("keep", max(n_old, 1), np.int64)
        _flags[_blocks(both), THREADS](
            tmp.ints, tmp.floats, tmp.small, found, f["convex"],
            -1.0 if drop_gap is None else float(drop_gap), node_pos, vert_pos, f["seg_a"],
            f["seg_b"], f["seg_next"], f["seg_prev"], old.ints, old.floats, old.small, n_old,
            seen, stay, keep,
        )  # fmt: skip
        stay_ptr = self._scratch("stay_ptr", found + 1, np.int64)
        keep_ptr = self._scratch("keep_ptr", n_old + 1, np.int64)
        fill = self._scratch("fill", both + 1, np.int64)
        _scan(stay, found, stay_ptr, fill, self._tiles)
        _scan(keep, n_old, keep_ptr, fill, self._tiles)
        n_stay = _int_at(stay_ptr, found)
        n_keep = _int_at(keep_ptr, n_old)
        n_drop = found - n_stay
        stay_idx = self._scratch("stay_idx", max(n_stay, 1), np.int64)
        drop_idx = self._scratch("drop_idx", max(n_drop, 1), np.int64)
        keep_idx = self._scratch("keep_idx", max(n_keep, 1), np.int64)
        gone_idx = self._scratch("gone_idx", max(n_old - n_keep, 1), np.int64)
        _compact_index[_blocks(found), THREADS](stay, stay_ptr, found, stay_idx, drop_idx)
        _compact_index[g_old, THREADS](keep, keep_ptr, n_old, keep_idx, gone_idx)
        total = n_stay + n_keep
        if spare is not None and spare is not old and spare.capacity >= total:
            new = spare
        else:
            new = DeviceHistory(max(int(1.25 * total) + 16, old.capacity))
        _place[_blocks(total), THREADS](
            tmp.ints, tmp.floats, tmp.small, stay_idx, n_stay, old.ints, old.floats, old.small,
            keep_idx, n_keep, nb, new.ints, new.floats, new.small,
        )  # fmt: skip
        new.n = total
        missing = self._scratch("missing", 1, np.int64)
        missing[:1].copy_to_device(np.zeros(1, np.int64))
        _count_live_missing[g_old, THREADS](old.ints, old.floats, old.small, n_old, new.ints,
                                            total, nb, missing)  # fmt: skip
        d_node = self._scratch("d_node", max(n_drop, 1), np.int64)
        d_seg = self._scratch("d_seg", max(n_drop, 1), np.int64)
        d_shift = self._scratch("d_shift", max(n_drop, 1), np.float64)
        _take_dropped[_blocks(n_drop), THREADS](tmp.ints, tmp.floats, drop_idx, n_drop, d_node,
                                                d_seg, d_shift)  # fmt: skip
        self.dropped = (d_node, d_seg, d_shift, n_drop)
        report = {
            "found": found, "new": _int_at(fresh, 0), "retained": n_keep,
            "dropped_lost": n_drop, "dropped_live": _int_at(missing, 0),
            "cells": n_cells,
        }  # fmt: skip
        return new, report

    def node_ranges(self, hist: DeviceHistory, out=None):
        """The list's node ranges (``node_ptr``, n_nodes + 1 entries) on the device."""
        if out is None or out.shape[0] != self.n_nodes + 1:
            out = cuda.device_array(self.n_nodes + 1, np.int64)
        _node_ranges[_blocks(self.n_nodes + 1), THREADS](hist.ints, hist.n, self.n_nodes, out)
        return out

    def bond_damage(self, hist: DeviceHistory, node_ptr, node_damage) -> None:
        """``node_damage`` (device, one per node) raised to the list's bond damage."""
        _bond_damage[_blocks(self.n_nodes), THREADS](node_ptr, self.n_nodes, hist.floats,
                                                     hist.small, node_damage)  # fmt: skip

    def set_dropped(self, dropped) -> None:
        """The lost contacts a rebuild left out, from host arrays ``(node, seg, shift)``
        (a rebuild made on the host, a checkpoint) or ``()``."""
        if not dropped or dropped[0].size == 0:
            self.dropped = None
            return
        node, seg, shift = (np.ascontiguousarray(a) for a in dropped)
        up = cuda.to_device
        self.dropped = (up(node.astype(np.int64)), up(seg.astype(np.int64)),
                        up(shift.astype(np.float64)), int(node.size))  # fmt: skip

    def dropped_host(self) -> tuple:
        """The last rebuild's dropped contacts as host arrays ``(node, seg, shift)``, or
        ``()`` when it left none out."""
        if self.dropped is None or self.dropped[3] == 0:
            return ()
        n = self.dropped[3]
        return tuple(a.copy_to_host()[:n] for a in self.dropped[:3])

    def touching_dropped(self, node_pos, vert_pos) -> int:
        """How many of the last rebuild's dropped contacts may touch at these positions."""
        if self.dropped is None or self.dropped[3] == 0:
            return 0
        d_node, d_seg, d_shift, n_drop = self.dropped
        late = cuda.to_device(np.zeros(1, np.int64))
        f = self.fixed
        _count_touching[_blocks(n_drop), THREADS](
            node_pos, vert_pos, f["seg_a"], f["seg_b"], f["seg_next"], f["seg_prev"], d_node,
            d_seg, d_shift, n_drop, late,
        )  # fmt: skip
        return int(late.copy_to_host()[0])


def _broad_cell() -> float:
    from .history import BROAD_CELL

    return BROAD_CELL


def _max_search_cells() -> int:
    from .history import MAX_SEARCH_CELLS

    return MAX_SEARCH_CELLS
