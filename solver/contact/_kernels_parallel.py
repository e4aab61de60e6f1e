"""The contact kernel on numba's threads, with the serial kernel's bits.

:func:`contact_forces_parallel` takes the serial
:func:`~labquake.solver.contact._kernels.contact_forces`' arguments plus a scratch array
``rec`` of shape (REC_ROWS, capacity) and the thread count before ``energy``;
:func:`contact_forces_planned` does the same on a :func:`chunk_plan` kept from one rebuild
to the next.  Both update each contact with the serial kernel's own
:func:`~labquake.solver.contact._kernels.contact_update` and differ from it only in where
they add its forces, so that the bits do not depend on the number of threads:

* a node's contacts are consecutive (the list is sorted by node): a chunk adds to its nodes
  directly, except to the node it shares with the chunk before, whose forces it keeps in
  scratch columns, added after the earlier chunk's;
* a contact sends the segment side to two vertices of its partner body, and the partner
  stays the same while the node walks along its contour: the first chunk (in the contacts'
  order) with a contact on a body adds to that body's vertices directly, every later chunk
  keeps what it sends there in scratch columns, which are added chunk after chunk once all
  chunks are done.

The plan lists, per chunk, the contacts that go through the scratch, so the kernel reads no
body per contact; each contact does that bookkeeping first in its iteration, so that no
exit path can leave the list behind.  Every node and vertex so receives its terms in the
serial kernel's order, so the forces and energies are the serial kernel's bits whatever the
number of threads, on models where a vertex belongs to the segments of one body only
(checked by :func:`~labquake.solver.integration.dynamics.thread_safe_model`).  Only the
contacts on a body first reached by an earlier chunk go through the scratch: a band along
each chunk boundary and, in a sawcut, the band of the upper grain layer along the fault,
reached first by the lower layer's contacts (7 % of the contacts of ``sawcut-S45`` in 4
chunks, 27 % of the 25 µm demo's, whose grain bands are 8 grains thick).  (The range
function is called from the ``prange`` loop, not inlined into it: inlined at numba's IR
level, the walk sent the parfor reduction analysis into endless recursion, numba 0.68.)
"""

import numpy as np
from numba import njit, prange

from ._kernels import (
    ACC_ELASTIC,
    ACC_STRIP,
    ENERGY_BLOCK,
    N_LAWS,
    PRANGE_ONLY,
    add_energy,
    contact_update,
    group_sums,
)

__all__ = ["REC_ROWS", "chunk_plan", "contact_forces_parallel", "contact_forces_planned"]

# rows of the scratch array: 0-3 and 4-7 what a contact sends to its segment's vertices a and
# b (elastic x, y, damping x, y), 8-9 the vertices; 10-13 what a node shared with the chunk
# before receives, 14 whether that contact sent anything (1) or not (0)
REC_ROWS = 15
CHUNKS_PER_THREAD = 2  # contact chunks per thread (scheduling only: the bits do not depend on it)


@njit(cache=True, error_model="numpy", _nrt=False)
def _contact_range(
    i0, i1, chunk, straddle, scratch_start, scratch, node_pos, node_vel, node_invm, node_w,
    vert_pos, vert_vel, vert_invm, seg_a, seg_b, seg_next, seg_prev, seg_corner, c_node,
    c_body, c_seg, c_t, c_dn, c_dt, c_pn, c_pt, c_damage, c_dmax, c_slip, c_lost, c_law, c_w,
    c_shift, n_contacts, law, c_damp, node_f, vert_f, rec, blk, energy,
):  # fmt: skip
    """The serial kernel's update of contacts ``i0:i1`` (whole energy blocks), chunk
    ``chunk``: forces added to the nodes other than ``straddle`` (the node shared with
    the chunk before, -1 for none; its forces go to rows 10-14 of its contacts'
    columns of ``rec``) and to the vertices of the bodies that this chunk reaches first;
    the contacts listed in ``scratch[scratch_start[chunk]:]`` (up to its -1) send their
    segment side to rows 0-9 of ``rec``, column ``p - chunk`` for list entry ``p``
    (row 8 -1: nothing sent), its blocks' energy sums to their rows of ``blk``.
    """
    # the loop counts from 0 after a test of i0's sign: LLVM then knows every i >= 0 and
    # drops the negative-index wrap of each c_*[i] (for i in range(i0, i1) kept it, 5-7 %
    # of the range's time at 1e4 grains)
    if i0 < 0:
        return 0
    p = scratch_start[chunk]
    nxt = scratch[p]
    # the contacts on the node shared with the chunk before (the first ones) start marked
    # as having sent nothing, whatever path they take below
    k_ = i0
    while k_ < i1 and c_node[k_] == straddle:
        rec[14, k_] = 0.0
        k_ += 1
    sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    stuck = 0
    split = c_damp.shape[0] > 0
    nodes = (node_pos, node_vel, node_invm, node_w)
    verts = (vert_pos, vert_vel, vert_invm)
    segs = (seg_a, seg_b, seg_next, seg_prev, seg_corner)
    state = (c_node, c_seg, c_t, c_dn, c_dt, c_pn, c_pt, c_damage, c_dmax, c_slip, c_lost,
             c_law, c_w, c_shift)  # fmt: skip
    for k_ in range(i1 - i0):
        i = i0 + k_
        # the scratch bookkeeping first, whatever path the contact takes below: whether it
        # is listed, its column then marked empty until the vertex block fills it
        listed = i == nxt
        col = p - chunk
        if listed:
            rec[8, col] = -1.0
            p += 1
            nxt = scratch[p]
        (
            n, a, b, hit, row, dw, e_el, active, fx, fy, fdx, fdy,
            fa0, fa1, fa2, fa3, fb0, fb1, fb2, fb3,
        ) = contact_update(i, nodes, verts, segs, state, law, c_damp, split, energy)  # fmt: skip
        if hit:
            stuck += 1
        sums = add_energy(sums, row, dw, e_el)
        if i % ENERGY_BLOCK == ENERGY_BLOCK - 1 or i == n_contacts - 1:
            for k in range(ACC_STRIP):
                blk[i // ENERGY_BLOCK, k] = sums[k]
            sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if not active:
            continue
        # the node side: directly, or (the node shared with the chunk before) to rec
        if c_node[i] != straddle:
            node_f[n, 0] += fx
            node_f[n, 1] += fy
            node_f[n, 2] += fdx
            node_f[n, 3] += fdy
        else:
            rec[10, i] = fx
            rec[11, i] = fy
            rec[12, i] = fdx
            rec[13, i] = fdy
            rec[14, i] = 1.0
        # the segment side: directly to a body this chunk reached first, else to rec
        if not listed:
            vert_f[a, 0] += fa0
            vert_f[a, 1] += fa1
            vert_f[b, 0] += fb0
            vert_f[b, 1] += fb1
            vert_f[a, 2] += fa2
            vert_f[a, 3] += fa3
            vert_f[b, 2] += fb2
            vert_f[b, 3] += fb3
        else:
            rec[0, col] = fa0
            rec[1, col] = fa1
            rec[4, col] = fb0
            rec[5, col] = fb1
            rec[2, col] = fa2
            rec[3, col] = fa3
            rec[6, col] = fb2
            rec[7, col] = fb3
            rec[8, col] = a
            rec[9, col] = b
    return stuck


# fmt: off
@njit(cache=True)
def chunk_plan(c_node, c_body, n_contacts, n_jobs):
    """How :func:`contact_forces_planned` cuts contacts ``0:n_contacts`` for ``n_jobs``
    threads: the chunks' first contacts ``start`` (whole energy blocks of ``ENERGY_BLOCK``
    contacts, one more entry than chunks), the node each chunk shares with the one before
    (``straddle``, -1: none), and
    the contacts that send their segment side through the scratch because an earlier chunk
    reached their partner body first: chunk ``k``'s in ``scratch[scratch_start[k]:]`` in
    increasing order, then -1.  It depends on the contact list only (nodes and partner
    bodies), so a run computes it once per rebuild (a pass over ``c_body`` that cost 0.9 ms
    of each S45 step when the kernel redid it every step), and the kernel compares each
    contact with the next listed one instead of reading its body's first chunk (a load of
    ``c_body`` and one of the body's entry per contact: ≈ 4 % of the range's time).
    """
    n_blocks = (n_contacts + ENERGY_BLOCK - 1) // ENERGY_BLOCK
    n_chunks = max(min(n_blocks, CHUNKS_PER_THREAD * n_jobs), 1)
    start = np.empty(n_chunks + 1, np.int64)
    for chunk in range(n_chunks + 1):
        start[chunk] = min(chunk * n_blocks // n_chunks * ENERGY_BLOCK, n_contacts)
    straddle = np.full(n_chunks, -1, np.int64)
    for chunk in range(1, n_chunks):
        i = start[chunk]
        if i < n_contacts and c_node[i] == c_node[i - 1]:
            straddle[chunk] = c_node[i]
    n_bodies = 1
    for i in range(n_contacts):
        n_bodies = max(n_bodies, c_body[i] + 1)
    first = np.full(n_bodies, -1, np.int64)
    n_scratch = 0
    for chunk in range(n_chunks):
        for i in range(start[chunk], start[chunk + 1]):
            if first[c_body[i]] < 0:
                first[c_body[i]] = chunk
            elif first[c_body[i]] != chunk:
                n_scratch += 1
    scratch_start = np.empty(n_chunks + 1, np.int64)
    scratch = np.empty(n_scratch + n_chunks, np.int64)
    p = 0
    for chunk in range(n_chunks):
        scratch_start[chunk] = p
        for i in range(start[chunk], start[chunk + 1]):
            if first[c_body[i]] != chunk:
                scratch[p] = i
                p += 1
        scratch[p] = -1
        p += 1
    scratch_start[n_chunks] = p
    return start, straddle, scratch_start, scratch


@njit(cache=True)
def contact_forces_parallel(
    node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a, seg_b,
    seg_next, seg_prev, seg_corner, c_node, c_body, c_seg, c_t, c_dn, c_dt, c_pn, c_pt,
    c_damage, c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts, law, c_damp, node_f,
    vert_f, acc, rec, n_jobs, energy,
):
    """:func:`~labquake.solver.contact._kernels.contact_forces` on numba's threads, with its
    bits: ``rec`` is a scratch array of shape (REC_ROWS, capacity), ``n_jobs`` the number of
    numba's threads (``numba.get_num_threads()``; read inside, it would keep the kernel out
    of the cache).  :func:`contact_forces_planned` with the :func:`chunk_plan` made here
    (a run keeps the plan between rebuilds instead).
    """
    start, straddle, scratch_start, scratch = chunk_plan(c_node, c_body, n_contacts, n_jobs)
    return contact_forces_planned(
        node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a, seg_b,
        seg_next, seg_prev, seg_corner, c_node, c_body, c_seg, c_t, c_dn, c_dt, c_pn, c_pt,
        c_damage, c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts, law, c_damp, node_f,
        vert_f, acc, rec, start, straddle, scratch_start, scratch, n_jobs, energy,
    )


@njit(cache=True, parallel=PRANGE_ONLY)
def contact_forces_planned(
    node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a, seg_b,
    seg_next, seg_prev, seg_corner, c_node, c_body, c_seg, c_t, c_dn, c_dt, c_pn, c_pt,
    c_damage, c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts, law, c_damp, node_f,
    vert_f, acc, rec, start, straddle, scratch_start, scratch, n_jobs, energy,
):
    """:func:`contact_forces_parallel` on the chunks of a :func:`chunk_plan` of these
    contacts (``start``, ``straddle``, ``scratch_start``, ``scratch``; a plan of another
    list would race).

    The contacts are updated in chunks of whole energy blocks (:func:`_contact_range`), which
    add to their own nodes and to the vertices of the bodies they reach first directly and
    keep the rest in ``rec``; those terms are then added chunk by chunk, in the contacts'
    order, and the blocks' energies block by block: the serial kernel's order, its bits.
    """
    n_blocks = (n_contacts + ENERGY_BLOCK - 1) // ENERGY_BLOCK
    blk = np.zeros((max(n_blocks, 1), ACC_STRIP))
    n_chunks = straddle.shape[0]
    n_nodes = node_f.shape[0]
    n_vert = vert_f.shape[0]
    for job in prange(n_jobs):
        node_f[job * n_nodes // n_jobs : (job + 1) * n_nodes // n_jobs, :] = 0.0
        vert_f[job * n_vert // n_jobs : (job + 1) * n_vert // n_jobs, :] = 0.0
    stuck = 0
    for chunk in prange(n_chunks):
        # (np.int64: numba types the index uint64 in the threaded loop and int64 where it
        # first types the body, and would compile the chunk's update for both)
        stuck += _contact_range(
            start[chunk], start[chunk + 1], np.int64(chunk), straddle[chunk], scratch_start,
            scratch, node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a,
            seg_b, seg_next, seg_prev, seg_corner, c_node, c_body, c_seg, c_t, c_dn, c_dt,
            c_pn, c_pt, c_damage, c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts,
            law, c_damp, node_f, vert_f, rec, blk, energy,
        )
    for chunk in range(n_chunks):
        n = straddle[chunk]
        if n >= 0:
            i = start[chunk]
            while i < start[chunk + 1] and c_node[i] == n:
                if rec[14, i] != 0.0:
                    for k in range(4):
                        node_f[n, k] += rec[10 + k, i]
                i += 1
        for p in range(scratch_start[chunk], scratch_start[chunk + 1] - 1):
            e = p - chunk
            a = int(rec[8, e])
            if a < 0:
                continue
            b = int(rec[9, e])
            for k in range(4):
                vert_f[a, k] += rec[k, e]
            for k in range(4):
                vert_f[b, k] += rec[4 + k, e]
    acc[:ACC_STRIP] = 0.0
    for k in range(ACC_STRIP):
        acc[k] = group_sums(blk[:, k], n_blocks, 0.0)
    if not energy:
        acc[ACC_ELASTIC : ACC_ELASTIC + N_LAWS] = np.nan
    return stuck
# fmt: on
