"""CUDA kernels of the contact forces: the serial kernel's update, one thread per contact,
and gathers in a fixed order instead of atomic additions of floats.

Each thread updates its contact with :func:`~labquake.solver.contact._kernels.contact_update`,
the same function the serial and threaded CPU kernels call (numba compiles it for the device
from its Python source), and writes what the contact sends into a record row instead of
adding it to the nodes and vertices.  The records are then gathered:

* **nodes**: the contact list is sorted by node, so a node's contacts are the range
  ``node_ptr[n]:node_ptr[n + 1]`` of the list (made once per rebuild), summed in order;
* **vertices**: a contact sends its segment side to the two vertices of the segment it
  projects on after its walk, which can change every step.  Each step the active contacts
  are listed per segment (counted with integer atomics, placed, then each contact moved to
  its rank by contact index in its list: no list is sorted on one thread, and a rigid
  plate's face holds hundreds), and each vertex merges the lists of its segments (a vertex
  is the end ``a`` or ``b`` of at most a few segments: a static incidence) by contact
  index; then it adds what the nodes on its own segments pass on
  (``scatter_node_forces``), in node order;
* **energies**: one thread per block of ``ENERGY_BLOCK`` contacts sums its block in the
  contacts' order, one thread per sum and group of ``SUM_GROUP`` blocks adds the group's
  blocks in order (a thread block per group), then one thread per sum adds the groups in
  order.

Every node and vertex so receives its terms in the serial kernel's order: the forces,
states and energies are the serial kernel's bits under numba's CUDA simulator, and on a
device they differ only by the floating-point contractions of its compiler (fused
multiply-adds), the same on every run.  No float is added atomically.

Under the simulator (``NUMBA_ENABLE_CUDASIM=1``) the threads run as Python and call the
CPU-compiled ``contact_update`` on the simulator's arrays unwrapped (:func:`_host`); on a
device, :func:`_host` is the identity.
"""

from __future__ import annotations

import sys

import numpy as np
from numba import config, cuda

from ._cuda_launch import Launcher
from ._kernels import (
    ACC_ELASTIC,
    ACC_STRIP,
    ENERGY_BLOCK,
    N_LAWS,
    SUM_GROUP,
    add_energy,
    contact_update,
)

__all__ = [
    "REC_F",
    "REC_I",
    "SIMULATOR",
    "THREADS",
    "ContactIncidence",
    "Scratch",
    "contact_forces_device",
    "contact_incidence",
    "node_ranges",
    "running",
]

SIMULATOR = bool(config.ENABLE_CUDASIM)
# threads per block of every launch (no kernel depends on it: each thread's work is set by
# its global index alone); the simulator runs each thread as a Python thread, so it gets
# blocks of 32, which start fewer threads for the tests' small models
THREADS = 32 if SIMULATOR else 128
# threads of the one-block prefix sums (segment lists, candidate lists)
SCAN_THREADS = 32 if SIMULATOR else 1024
# record columns: 0-3 the node's elastic x, y and damping x, y forces, 4-7 vertex a's,
# 8-11 vertex b's, 12 the bond work increment dw, 13 the weighted elastic energy, 14 active
REC_F = 15
# integer record columns: vertex a, vertex b, law row, walk limit hit
REC_I = 4


def _lock_simulator_shared_arrays() -> None:
    """Make the simulator's ``cuda.shared.array`` safe for its threads.

    The simulator keys a block's shared arrays by the calling line and creates one on the
    first call, by a look-up and then a store: two of a block's threads that are switched
    between those two get two arrays, and each sees only its own writes (a prefix sum then
    reads memory no thread wrote).  With Python's default switch interval of 5 ms that is
    rare; it is frequent once threads switch often.  Here the look-up and the store are
    done under one lock, the caller found from its frame (the same key, and much cheaper
    than the simulator's walk of the whole stack)."""
    import threading

    from numba.cuda.simulator import kernelapi

    shared = kernelapi.FakeCUDAShared
    if getattr(shared.array, "_labquake_locked", False):
        return
    unlocked = shared.array
    lock = threading.Lock()

    def array(self, shape, dtype, *args, **kwargs):
        if shape == 0 or args or kwargs:  # dynamic shared memory, an alignment: as before
            return unlocked(self, shape, dtype, *args, **kwargs)
        if isinstance(dtype, kernelapi.types.Type):
            dtype = kernelapi.numpy_support.as_dtype(dtype)
        frame = sys._getframe(1)
        caller = (frame.f_code.co_filename, frame.f_lineno)
        with lock:
            res = self._allocations.get(caller)
            if res is None:
                res = np.empty(shape, dtype)
                self._allocations[caller] = res
        return res

    array._labquake_locked = True
    shared.array = array


if SIMULATOR:
    _lock_simulator_shared_arrays()

    def _host(a):
        """The simulator's array as the numpy array it wraps (a CPU-compiled function
        cannot take the simulator's array types)."""
        a = a.__dict__.get("_item", a)  # the array type inside a simulated kernel
        return a.__dict__.get("_ary", a)

else:

    @cuda.jit(device=True)
    def _host(a):
        return a


@cuda.jit
def _update_contacts(
    halt, node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a, seg_b,
    seg_next, seg_prev, seg_corner, c_node, c_seg, c_t, c_dn, c_dt, c_pn, c_pt, c_damage,
    c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts, law, c_damp, split, energy,
    rec, rec_i,
):  # fmt: skip
    """One thread per contact: :func:`contact_update`, its result to row ``i`` of ``rec``
    and ``rec_i`` (nothing once ``halt[0]`` is set: see :func:`running`)."""
    i = cuda.grid(1)
    if i >= n_contacts or halt[0] != 0.0:
        return
    nodes = (_host(node_pos), _host(node_vel), _host(node_invm), _host(node_w))
    verts = (_host(vert_pos), _host(vert_vel), _host(vert_invm))
    segs = (_host(seg_a), _host(seg_b), _host(seg_next), _host(seg_prev), _host(seg_corner))
    state = (
        _host(c_node), _host(c_seg), _host(c_t), _host(c_dn), _host(c_dt), _host(c_pn),
        _host(c_pt), _host(c_damage), _host(c_dmax), _host(c_slip), _host(c_lost),
        _host(c_law), _host(c_w), _host(c_shift),
    )  # fmt: skip
    d_law = _host(law)
    d_damp = _host(c_damp)
    (
        _, a, b, hit, row, dw, e_el, active, fx, fy, fdx, fdy,
        fa0, fa1, fa2, fa3, fb0, fb1, fb2, fb3,
    ) = contact_update(i, nodes, verts, segs, state, d_law, d_damp, split, energy)  # fmt: skip
    rec[i, 0] = fx
    rec[i, 1] = fy
    rec[i, 2] = fdx
    rec[i, 3] = fdy
    rec[i, 4] = fa0
    rec[i, 5] = fa1
    rec[i, 6] = fa2
    rec[i, 7] = fa3
    rec[i, 8] = fb0
    rec[i, 9] = fb1
    rec[i, 10] = fb2
    rec[i, 11] = fb3
    rec[i, 12] = dw
    rec[i, 13] = e_el
    rec[i, 14] = 1.0 if active else 0.0
    rec_i[i, 0] = a
    rec_i[i, 1] = b
    rec_i[i, 2] = row
    rec_i[i, 3] = 1 if hit else 0


@cuda.jit
def _count_segments(c_seg, rec, n_contacts, seg_count):
    """Active contacts per segment (integer atomics: the counts do not depend on order)."""
    i = cuda.grid(1)
    if i < n_contacts and rec[i, 14] != 0.0:
        cuda.atomic.add(seg_count, c_seg[i], 1)


@cuda.jit(device=True)
def _scan_runs(tot, s, width):
    """The block's runs: thread ``t``'s total ``s`` into ``tot[t]``, then ``tot[:width]``
    scanned in place (inclusive, Hillis-Steele); every thread of the block calls it."""
    t = cuda.threadIdx.x
    tot[t] = s
    cuda.syncthreads()
    off = 1
    while off < width:
        v = tot[t - off] if t >= off else 0
        cuda.syncthreads()
        tot[t] += v
        cuda.syncthreads()
        off *= 2


@cuda.jit(device=True)
def _write_run(count, lo, hi, p, ptr, fill, clear):
    """Pointers of entries ``lo:hi`` from ``p`` on; ``fill`` zeroed, ``count`` too when
    ``clear``; returns the pointer after them."""
    for j in range(lo, hi):
        c = count[j]
        ptr[j] = p
        fill[j] = 0
        if clear:
            count[j] = 0
        p += c
    return p


@cuda.jit
def _block_scan(count, n, ptr, fill, clear):
    """``ptr[:n + 1]``: the exclusive prefix sum of ``count[:n]``, in one block of
    SCAN_THREADS threads (each sums a run of entries, the runs' totals are scanned in shared
    memory, each writes its run's pointers); ``fill[:n]`` zeroed, and ``count[:n]`` too
    when ``clear`` (ready for the next count).  Integer sums: the same in any order."""
    t = cuda.threadIdx.x
    run = (n + SCAN_THREADS - 1) // SCAN_THREADS
    lo = min(t * run, n)
    hi = min(lo + run, n)
    s = 0
    for j in range(lo, hi):
        s += count[j]
    tot = cuda.shared.array(SCAN_THREADS, np.int64)
    _scan_runs(tot, s, SCAN_THREADS)
    end = _write_run(count, lo, hi, tot[t] - s, ptr, fill, clear)
    if t == SCAN_THREADS - 1:
        ptr[n] = end


# the tiles of a long prefix sum (:func:`device_scan`): TILE_THREADS threads of a block,
# TILE_ITEMS consecutive entries each; a sum longer than one tile goes by three launches
# (the tiles' totals, their prefix sum in one block, each tile's pointers) instead of one
# block of SCAN_THREADS threads that each walk n / SCAN_THREADS entries
# (the simulator runs each thread as a Python thread: small tiles there, and the tests'
# small models' sums in one block, the tiles checked on their own)
TILE_THREADS = 8 if SIMULATOR else 256
TILE_ITEMS = 4 if SIMULATOR else 8
TILE = TILE_THREADS * TILE_ITEMS
# the longest sum left to the one-block kernel
ONE_BLOCK_SCAN = 8192


@cuda.jit(device=True)
def _tile_sum(count, n, b):
    """Thread's run of tile ``b`` (its TILE_ITEMS entries, clipped to ``n``): its bounds
    and total."""
    lo = min(b * TILE + cuda.threadIdx.x * TILE_ITEMS, n)
    hi = min(lo + TILE_ITEMS, n)
    s = 0
    for j in range(lo, hi):
        s += count[j]
    return lo, hi, s


@cuda.jit
def _tile_totals(count, n, totals):
    """``totals[b]``: the sum of tile ``b`` of ``count[:n]`` (one block per tile)."""
    b = cuda.blockIdx.x
    _, _, s = _tile_sum(count, n, b)
    part = cuda.shared.array(TILE_THREADS, np.int64)
    t = cuda.threadIdx.x
    part[t] = s
    cuda.syncthreads()
    width = TILE_THREADS // 2
    while width > 0:
        if t < width:
            part[t] += part[t + width]
        cuda.syncthreads()
        width //= 2
    if t == 0:
        totals[b] = part[0]


@cuda.jit
def _tile_pointers(count, n, offsets, ptr, fill, clear):
    """Tile ``b``'s pointers: ``offsets[b]`` (the tiles before it) plus the exclusive
    prefix sum within the tile (its threads' runs scanned in shared memory); ``fill``
    zeroed, ``count`` too when ``clear``; the last tile writes ``ptr[n]``."""
    b = cuda.blockIdx.x
    t = cuda.threadIdx.x
    lo, hi, s = _tile_sum(count, n, b)
    tot = cuda.shared.array(TILE_THREADS, np.int64)
    _scan_runs(tot, s, TILE_THREADS)
    end = _write_run(count, lo, hi, offsets[b] + tot[t] - s, ptr, fill, clear)
    if t == TILE_THREADS - 1 and b == cuda.gridDim.x - 1:
        ptr[n] = end


def scan_scratch(n: int, scratch) -> tuple:
    """The arrays :func:`device_scan` of ``n`` entries uses beyond its arguments, tiled:
    allocated before a count that the scan clears, so that no allocation fails between."""
    n_tiles = (n + TILE - 1) // TILE
    return (scratch.get("scan_totals", n_tiles, (), np.int64),
            scratch.get("scan_offsets", n_tiles + 1, (), np.int64),
            scratch.get("scan_fill", n_tiles, (), np.int64))  # fmt: skip


def device_scan(count, n: int, ptr, fill, clear: bool, scratch,
                one_block: int = ONE_BLOCK_SCAN) -> None:  # fmt: skip
    """``ptr[:n + 1]``: the exclusive prefix sum of ``count[:n]`` (``fill[:n]`` zeroed,
    ``count[:n]`` too when ``clear``), without a host read: up to ``one_block`` entries
    by :func:`_block_scan`, longer ones by tiles (:func:`_tile_totals`, the tiles' totals
    by :func:`_block_scan`, :func:`_tile_pointers`).  Integer sums: the same in any
    order."""
    L = scratch.launch
    if n <= one_block:
        L(_block_scan, 1, SCAN_THREADS, count, n, ptr, fill, clear)
        return
    n_tiles = (n + TILE - 1) // TILE
    totals, offsets, spare = scan_scratch(n, scratch)
    L(_tile_totals, n_tiles, TILE_THREADS, count, n, totals)
    L(_block_scan, 1, SCAN_THREADS, totals, n_tiles, offsets, spare, False)
    L(_tile_pointers, n_tiles, TILE_THREADS, count, n, offsets, ptr, fill, clear)


# the simulator's atomics come in about the threads' order, which leaves each list nearly
# sorted: there each list is filled from its end, the reverse order, so that the tests see
# the ranks (:func:`_rank_segments`), not the arrival order, put every list in order
_FILL_REVERSED = SIMULATOR


@cuda.jit
def _fill_segments(c_seg, rec, n_contacts, seg_ptr, seg_fill, seg_list):
    i = cuda.grid(1)
    if i < n_contacts and rec[i, 14] != 0.0:
        j = c_seg[i]
        k = cuda.atomic.add(seg_fill, j, 1)
        if _FILL_REVERSED:
            seg_list[seg_ptr[j + 1] - 1 - k] = i
        else:
            seg_list[seg_ptr[j] + k] = i


@cuda.jit
def _rank_segments(c_seg, rec, n_contacts, seg_ptr, seg_list, ranked):
    """Each active contact at its place in its segment's list ordered by contact index:
    its rank among the entries the atomics placed in any order (``seg_list``), written
    into ``ranked``.  No list is sorted by one thread: a rigid plate's face is one segment
    that hundreds of contacts project on, which an insertion sort would shift n^2/4 times
    on one thread at every step; here each contact reads its list once."""
    i = cuda.grid(1)
    if i < n_contacts and rec[i, 14] != 0.0:
        j = c_seg[i]
        lo = seg_ptr[j]
        rank = 0
        for p in range(lo, seg_ptr[j + 1]):
            if seg_list[p] < i:
                rank += 1
        ranked[lo + rank] = i


@cuda.jit(device=True)
def insertion_sort(keys, lo, hi):
    """``keys[lo:hi]`` sorted in place (a short list)."""
    for p in range(lo + 1, hi):
        x = keys[p]
        q = p - 1
        while q >= lo and keys[q] > x:
            keys[q + 1] = keys[q]
            q -= 1
        keys[q + 1] = x


@cuda.jit
def _sort_segment_lists(seg_ptr, n_seg, seg_list):
    """Each segment's contacts by index (insertion sort: a segment holds a few contacts)."""
    j = cuda.grid(1)
    if j < n_seg:
        insertion_sort(seg_list, seg_ptr[j], seg_ptr[j + 1])


@cuda.jit(device=True)
def _node_sums(node_ptr, rec, n):
    """Node ``n``'s forces: its active contacts (a range of the sorted list) in order."""
    s0 = s1 = s2 = s3 = 0.0
    for i in range(node_ptr[n], node_ptr[n + 1]):
        if rec[i, 14] != 0.0:
            s0 += rec[i, 0]
            s1 += rec[i, 1]
            s2 += rec[i, 2]
            s3 += rec[i, 3]
    return s0, s1, s2, s3


@cuda.jit
def _gather_nodes(node_ptr, n_nodes, rec, node_f):
    """Each node's forces (:func:`_node_sums`)."""
    n = cuda.grid(1)
    if n < n_nodes:
        s0, s1, s2, s3 = _node_sums(node_ptr, rec, n)
        node_f[n, 0] = s0
        node_f[n, 1] = s1
        node_f[n, 2] = s2
        node_f[n, 3] = s3


@cuda.jit
def _gather_vertices(
    vseg_ptr, vseg_seg, vseg_end, vnode_ptr, vnode_node, vnode_end, node_xi, seg_ptr,
    seg_list, rec, node_ptr, n_vert, vert_f,
):  # fmt: skip
    """Each vertex's forces: the segment sides of the contacts on its segments, merged by
    contact index (the serial kernel's order), then its nodes' shares in node order (each
    node's forces summed here as :func:`_gather_nodes` sums them)."""
    v = cuda.grid(1)
    if v >= n_vert:
        return
    s0 = s1 = s2 = s3 = 0.0
    k0 = vseg_ptr[v]
    k1 = vseg_ptr[v + 1]
    # cursors into the lists of the vertex's segments: at most 8 (checked on the host)
    cur = cuda.local.array(8, np.int64)
    for k in range(k0, k1):
        cur[k - k0] = seg_ptr[vseg_seg[k]]
    while True:
        best = -1
        best_i = 0
        for k in range(k0, k1):
            p = cur[k - k0]
            if p < seg_ptr[vseg_seg[k] + 1]:
                i = seg_list[p]
                if best < 0 or i < best_i:
                    best = k
                    best_i = i
        if best < 0:
            break
        cur[best - k0] += 1
        col = 4 if vseg_end[best] == 0 else 8
        s0 += rec[best_i, col]
        s1 += rec[best_i, col + 1]
        s2 += rec[best_i, col + 2]
        s3 += rec[best_i, col + 3]
    for k in range(vnode_ptr[v], vnode_ptr[v + 1]):
        n = vnode_node[k]
        xi = node_xi[n]
        n0, n1, n2, n3 = _node_sums(node_ptr, rec, n)
        w = (1.0 - xi) if vnode_end[k] == 0 else xi
        s0 += w * n0
        s1 += w * n1
        s2 += w * n2
        s3 += w * n3
    vert_f[v, 0] = s0
    vert_f[v, 1] = s1
    vert_f[v, 2] = s2
    vert_f[v, 3] = s3


@cuda.jit
def _energy_blocks(rec, rec_i, n_contacts, blk, blk_hits, group, group_hits):
    """One thread per block of ENERGY_BLOCK contacts, one thread block of SUM_GROUP threads
    per group of blocks (launched so): each thread its block's energy sums by law in order,
    then the group's first threads one sum each over the group's blocks in order (the
    walks that hit their limit by the next thread)."""
    t = cuda.threadIdx.x
    g = cuda.blockIdx.x
    k = g * SUM_GROUP + t
    i0 = k * ENERGY_BLOCK
    if i0 < n_contacts:
        sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        hits = 0
        for i in range(i0, min(i0 + ENERGY_BLOCK, n_contacts)):
            row = rec_i[i, 2]
            dw = rec[i, 12]
            e_el = rec[i, 13]
            hits += rec_i[i, 3]
            sums = add_energy(sums, row, dw, e_el)
        for j in range(ACC_STRIP):
            blk[k, j] = sums[j]
        blk_hits[k] = hits
    cuda.syncthreads()  # (the group's blocks written, seen by the group's threads)
    n_blocks = (n_contacts + ENERGY_BLOCK - 1) // ENERGY_BLOCK
    b0 = g * SUM_GROUP
    b1 = min(b0 + SUM_GROUP, n_blocks)
    if t < ACC_STRIP:
        w = 0.0
        for b in range(b0, b1):
            w += blk[b, t]
        group[g, t] = w
    elif t == ACC_STRIP:
        h = 0
        for b in range(b0, b1):
            h += blk_hits[b]
        group_hits[g] = h


@cuda.jit
def _sum_blocks(halt, group, group_hits, n_groups, energy, acc, stuck):
    """The groups' sums in order into ``acc``, one thread per sum (each in the serial
    kernel's order), and the walks that hit their limit added to ``stuck[0]`` by one more
    (nothing once ``halt[0]`` is set)."""
    k = cuda.grid(1)
    if halt[0] != 0.0:
        return
    if k < ACC_STRIP:
        if not energy and k >= ACC_ELASTIC and k < ACC_ELASTIC + N_LAWS:
            acc[k] = np.nan
            return
        w = 0.0
        for g in range(n_groups):
            w += group[g, k]
        acc[k] = w
    elif k == ACC_STRIP:
        hits = 0
        for g in range(n_groups):
            hits += group_hits[g]
        stuck[0] += hits


class ContactIncidence:
    """What a vertex gathers from, fixed for a model: the segments it ends (``vseg_*``:
    CSR by vertex of segment and end, 0 = ``a``, 1 = ``b``) and the nodes on its own
    segments (``vnode_*``: CSR by vertex of node and end, in node order)."""

    def __init__(self, vseg_ptr, vseg_seg, vseg_end, vnode_ptr, vnode_node, vnode_end):
        self.vseg_ptr = vseg_ptr
        self.vseg_seg = vseg_seg
        self.vseg_end = vseg_end
        self.vnode_ptr = vnode_ptr
        self.vnode_node = vnode_node
        self.vnode_end = vnode_end


def _csr(keys: np.ndarray, n: int):
    """Stable CSR of ``keys`` (< n): the pointer array and the order of the entries."""
    order = np.argsort(keys, kind="stable")
    ptr = np.zeros(n + 1, np.int64)
    np.cumsum(np.bincount(keys, minlength=n), out=ptr[1:])
    return ptr, order


def contact_incidence(seg_a, seg_b, node_va, node_vb, n_vert) -> ContactIncidence:
    """The static incidence of vertices on segments and nodes (see :class:`ContactIncidence`).

    Raises ``ValueError`` if a vertex ends more than 8 segments (the gather's cursor array).
    """
    seg_a = np.asarray(seg_a, np.int64)
    seg_b = np.asarray(seg_b, np.int64)
    n_seg = seg_a.size
    ends = np.concatenate([seg_a, seg_b])
    vseg_ptr, order = _csr(ends, n_vert)
    width = int(np.diff(vseg_ptr).max(initial=0))
    if width > 8:
        v = int(np.argmax(np.diff(vseg_ptr)))
        raise ValueError(f"vertex {v} ends {width} segments; the CUDA gather takes at most 8")
    vseg_seg = (order % n_seg).astype(np.int64)
    vseg_end = (order // n_seg).astype(np.int64)
    node_va = np.asarray(node_va, np.int64)
    node_vb = np.asarray(node_vb, np.int64)
    n_nodes = node_va.size
    # node order within a vertex, then a before b (the serial scatter's order: node by
    # node, its a then its b)
    owners = np.concatenate([node_va, node_vb])
    idx = np.concatenate([np.arange(n_nodes) * 2, np.arange(n_nodes) * 2 + 1])
    order = np.lexsort((idx, owners))
    vnode_ptr = np.zeros(n_vert + 1, np.int64)
    np.cumsum(np.bincount(owners, minlength=n_vert), out=vnode_ptr[1:])
    vnode_node = (idx[order] // 2).astype(np.int64)
    vnode_end = (idx[order] % 2).astype(np.int64)
    return ContactIncidence(vseg_ptr, vseg_seg, vseg_end, vnode_ptr, vnode_node, vnode_end)


def node_ranges(c_node, n_contacts: int, n_nodes: int) -> np.ndarray:
    """``node_ptr``: the contacts of node ``n`` are ``node_ptr[n]:node_ptr[n + 1]`` of the
    list (sorted by node, as a contact history keeps it; made once per rebuild)."""
    c_node = np.asarray(c_node[:n_contacts], np.int64)
    if n_contacts and (np.diff(c_node) < 0).any():
        raise ValueError("the contact list is not sorted by node")
    return np.searchsorted(c_node, np.arange(n_nodes + 1)).astype(np.int64)


# the host arrays the device writes, copied back after the call
_WRITTEN = (
    "c_seg", "c_t", "c_dn", "c_dt", "c_pn", "c_pt", "c_damage", "c_dmax", "c_slip", "c_lost",
    "c_damp", "node_f", "vert_f", "acc",
)  # fmt: skip


def _blocks(n: int) -> int:
    return max((n + THREADS - 1) // THREADS, 1)


def contact_forces_device(
    node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a, seg_b,
    seg_next, seg_prev, seg_corner, c_node, c_body, c_seg, c_t, c_dn, c_dt, c_pn, c_pt,
    c_damage, c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts, law, c_damp, node_f,
    vert_f, acc, energy, node_va, node_vb, node_xi, incidence=None, node_ptr=None,
    stuck_out=None, scratch=None, halt=None, node_forces=True,
):  # fmt: skip
    """:func:`~labquake.solver.contact._kernels.contact_forces` followed by
    :func:`~labquake.solver.contact._kernels.scatter_node_forces`, on the CUDA device.

    Takes the serial kernel's arguments (host arrays or device arrays; host arrays are
    copied there and back, the contacts' state and the outputs included) plus the nodes'
    own segment ends and parameters (``node_va``, ``node_vb``, ``node_xi``), and optionally
    the model's :func:`contact_incidence` and the list's :func:`node_ranges` (made here
    when not given; host or device arrays).  ``c_body`` is not read: a contact's vertices
    come from its segment.  Returns the number of contacts whose walk hit its limit, or,
    given a device array ``stuck_out`` of one int64, adds that number to it on the device
    and returns None (no transfer to the host).  ``scratch`` (a :class:`Scratch`) keeps
    the per-step arrays between calls: a step then allocates nothing on the device.
    ``halt`` (a device array, see :func:`running`): the contacts' states, ``acc`` and the
    walk count are left as they are once ``halt[0]`` is set.  Without ``node_forces``,
    ``node_f`` is not written (the vertices sum their nodes' forces themselves).
    """
    del c_body
    n_vert = vert_pos.shape[0]
    n_nodes = node_pos.shape[0]
    n_seg = seg_a.shape[0]
    if incidence is None:
        incidence = contact_incidence(seg_a, seg_b, node_va, node_vb, n_vert)
    if node_ptr is None:
        node_ptr = node_ranges(c_node, n_contacts, n_nodes)
    host = {}

    def dev(name, a):
        if isinstance(a, np.ndarray):
            d = cuda.to_device(np.ascontiguousarray(a))
            host[name] = (a, d)
            return d
        return a

    args = [
        dev(k, a)
        for k, a in (
            ("node_pos", node_pos), ("node_vel", node_vel), ("node_invm", node_invm),
            ("node_w", node_w), ("vert_pos", vert_pos), ("vert_vel", vert_vel),
            ("vert_invm", vert_invm), ("seg_a", seg_a), ("seg_b", seg_b),
            ("seg_next", seg_next), ("seg_prev", seg_prev), ("seg_corner", seg_corner),
            ("c_node", c_node), ("c_seg", c_seg), ("c_t", c_t), ("c_dn", c_dn), ("c_dt", c_dt),
            ("c_pn", c_pn), ("c_pt", c_pt), ("c_damage", c_damage), ("c_dmax", c_dmax),
            ("c_slip", c_slip), ("c_lost", c_lost), ("c_law", c_law), ("c_w", c_w),
            ("c_shift", c_shift),
        )
    ]  # fmt: skip
    d_law = dev("law", law)
    d_damp = dev("c_damp", c_damp)
    split = c_damp.shape[0] > 0
    cap = max(n_contacts, 1)
    sc = scratch if scratch is not None else Scratch()
    rec = sc.get("contact_rec", cap, (REC_F,))
    rec_i = sc.get("contact_rec_i", cap, (REC_I,), np.int64)
    d_node_f = dev("node_f", node_f)
    d_vert_f = dev("vert_f", vert_f)
    d_acc = dev("acc", acc)
    inc = {k: _device(v) for k, v in vars(incidence).items()}
    d_node_ptr = _device(node_ptr)
    d_xi = dev("node_xi", node_xi)
    c_seg_d = args[13]
    g = _blocks(n_contacts)
    if halt is None:
        halt = running(sc)
    L = sc.launch
    L(_update_contacts, g, THREADS, halt, *args, n_contacts, d_law, d_damp, split, energy, rec,
                                 rec_i)  # fmt: skip
    # the counts are zero on entry: zeroed when made, and by each scan after its use; every
    # array the count and its scan use is allocated first, so that an allocation that fails
    # (out of device memory) cannot leave counts behind for the next call to start from
    seg_count = sc.get("seg_count", max(n_seg, 1), (), np.int64, zero=True)
    seg_ptr = sc.get("seg_ptr", n_seg + 1, (), np.int64)
    seg_fill = sc.get("seg_fill", max(n_seg, 1), (), np.int64)
    seg_list = sc.get("seg_list", cap, (), np.int64)
    ranked = sc.get("seg_ranked", cap, (), np.int64)
    if n_seg > ONE_BLOCK_SCAN:
        scan_scratch(n_seg, sc)
    L(_count_segments, g, THREADS, c_seg_d, rec, n_contacts, seg_count)
    device_scan(seg_count, n_seg, seg_ptr, seg_fill, True, sc)
    L(_fill_segments, g, THREADS, c_seg_d, rec, n_contacts, seg_ptr, seg_fill, seg_list)
    L(_rank_segments, g, THREADS, c_seg_d, rec, n_contacts, seg_ptr, seg_list, ranked)
    if node_forces:
        L(_gather_nodes, _blocks(n_nodes), THREADS, d_node_ptr, n_nodes, rec, d_node_f)
    L(_gather_vertices, _blocks(n_vert), THREADS,
        inc["vseg_ptr"], inc["vseg_seg"], inc["vseg_end"], inc["vnode_ptr"],
        inc["vnode_node"], inc["vnode_end"], d_xi, seg_ptr, ranked, rec, d_node_ptr, n_vert,
        d_vert_f,
    )  # fmt: skip
    n_blocks = max((n_contacts + ENERGY_BLOCK - 1) // ENERGY_BLOCK, 1)
    # (every block with contacts is written; no block is read without)
    n_groups = (n_blocks + SUM_GROUP - 1) // SUM_GROUP
    blk = sc.get("energy_blk", n_blocks, (ACC_STRIP,))
    blk_hits = sc.get("energy_hits", n_blocks, (), np.int64)
    group = sc.get("energy_group", n_groups, (ACC_STRIP,))
    group_hits = sc.get("energy_group_hits", n_groups, (), np.int64)
    stuck = cuda.to_device(np.zeros(1, np.int64)) if stuck_out is None else stuck_out
    L(_energy_blocks, n_groups, SUM_GROUP, rec, rec_i, n_contacts, blk, blk_hits, group,
                                        group_hits)  # fmt: skip
    L(_sum_blocks, 1, ACC_STRIP + 1, halt, group, group_hits, n_groups if n_contacts else 0,
                                  energy, d_acc, stuck)  # fmt: skip
    for name in _WRITTEN:
        if name in host:
            a, d = host[name]
            a[...] = d.copy_to_host()
    return None if stuck_out is not None else int(stuck.copy_to_host()[0])


class Scratch:
    """Device arrays kept between calls by name, grown (by a quarter, never shrunk) when a
    call needs more rows: the steps between two rebuilds allocate nothing on the device
    (an allocation is a driver call, far slower than the kernels of a small step)."""

    def __init__(self):
        self._arrays = {}
        # the launches of the kernels that take these arrays, their arguments prepared once
        self.launch = Launcher()

    def get(self, name: str, rows: int, shape=(), dtype=np.float64, zero=False):
        """A device array of at least ``rows`` rows of ``shape`` (contents undefined; zeros
        when ``zero`` and the array is new)."""
        a = self._arrays.get(name)
        if a is None or a.shape[0] < rows or tuple(a.shape)[1:] != tuple(shape) \
                or a.dtype != np.dtype(dtype):  # fmt: skip
            size = (max(int(1.25 * rows) + 16, 1), *shape)
            a = cuda.to_device(np.zeros(size, dtype)) if zero else cuda.device_array(size, dtype)
            self._arrays[name] = a
        return a


def running(scratch: Scratch):
    """A device ``halt`` array that never halts.

    The kernels of a step that write what outlives the step (positions and velocities,
    force categories, contact states, sums, work, energies, station rows) take a ``halt``
    array first and do nothing once ``halt[0]`` is nonzero: the device time loop queues
    several steps before it reads the device, and the step that must rebuild sets the flag,
    so the steps queued after it leave the state where that step left it.  Kernels that
    write only a step's own scratch (records, lists, the vertices and nodes) run on: what
    they write is read only by kernels that take the flag, and the rebuild that follows a
    halt computes the vertices and nodes again."""
    return scratch.get("never_halt", 3, (), np.float64, zero=True)


def _device(a):
    """A host array copied to the device; a device array as it is."""
    return cuda.to_device(a) if isinstance(a, np.ndarray) else a
