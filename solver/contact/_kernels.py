"""Numba kernels of the node-to-segment contacts: broad phase, narrow phase and forces.

Only ``@njit(cache=True)`` functions live here; :mod:`labquake.solver.contact.history` drives them.

Geometry is global and struct-of-arrays: contact *nodes* (points of a body contour that
probe other bodies) and *segments* between two *vertices*.  The kernels see vertices only:
positions, velocities and translational inverse masses, filled by whoever owns each vertex
(a rigid body, a deformable membrane point, a finite-element node in part 2), and they
scatter forces back to vertices, which the owners gather.  A node lies on its own segment at
parameter ξ and sends its force to that segment's vertices.  Nothing here knows whether a
segment is rigid or deformable: the moment that moves a segment-side force from the
projection point q to the node p (so that each pair acts at one point) is applied as a
couple of vertex forces normal to the segment, which gives a rigid owner exactly that
moment and a deformable one the matching work on its rotation.
"""

import math

import numpy as np
from numba import njit, prange
from numba.core.cpu import ParallelOptions

from ._czm_kernels import czm_elastic_energy, czm_law

# numba's parallel options of the threaded kernels: the explicit prange loops only.  With
# ``parallel=True`` numba also runs array expressions, np.zeros and slice assignments on its
# threads, outside any prange and in the serial branch too (n_jobs = 0): every step then
# wakes and joins the thread pool, which costs little on idle cores and, with another
# process on one of them, waits for it to be scheduled, three times the run's time
# (an options object, not a dict: numba pops the keys of a dict it is given.  numba's cache
# does not see a change here in the modules that import it: delete their caches after one)
PRANGE_ONLY = ParallelOptions({"prange": True, "comprehension": False, "reduction": False,
                               "inplace_binop": False, "setitem": False, "numpy": False,
                               "stencil": False, "fusion": False})  # fmt: skip

LAW_CZM = 0
LAW_WALL = 1  # frictional plate contact (row 1 of the law table)
LAW_MEMBRANE = 2  # frictional membrane contact (row 2)
LAW_TIE = 3  # unbreakable cohesive tie between the grain layer and its continuum (row 3)
LAW_BLOCK = 4  # frictional contact between continua, e.g. sample and loading block (row 4)
N_LAWS = 5
# laws whose contacts are frictional (no cohesion; penalty k, Coulomb mu, damping gamma)
FRICTIONAL_LAWS = (LAW_WALL, LAW_MEMBRANE, LAW_BLOCK)

# per-step energy accumulator: bond work of law L at ACC_BOND + L, stored elastic energy of
# law L at ACC_ELASTIC + L, then the strain energy of the membrane strips and of the
# finite elements
ACC_BOND = 0
ACC_ELASTIC = N_LAWS
ACC_STRIP = 2 * N_LAWS
ACC_FEM = 2 * N_LAWS + 1
ACC_N = 2 * N_LAWS + 2
# contacts per block of the energy sums (contact_forces): each block is summed in order,
# then the blocks by groups (SUM_GROUP), on the CPU's threads and on a CUDA device alike;
# small blocks give a device one thread per 64 contacts for the bond work it sums every step
ENERGY_BLOCK = 64
# blocks per group of every two-level sum (the contacts' energies, the step's work, the
# absorbing layers' reference work): each block is summed in order, each group of blocks
# in order, then the groups in order.  A CUDA device sums a group in one thread block of
# SUM_GROUP threads (each thread's block sum read by the group's first threads after a
# barrier), so that no thread adds more than SUM_GROUP terms plus one per group; the CPU's
# kernels add in the same order
SUM_GROUP = 64
# elements (or strip segments) per block of the strain energies' sums on a CUDA device
# (summed on the steps whose energies are wanted only)
STRAIN_BLOCK = 4096
# cells along a side of the broad phase's grid above which its box is taken for a blown-up
# run's (a 1 m sample in 50 um cells has 2e4)
MAX_CELLS_SIDE = 2.0**30


@njit(cache=True)
def _project(px, py, ax, ay, bx, by):
    """Parameter t of the projection of p on the line a-b, the segment length, tangent."""
    ex = bx - ax
    ey = by - ay
    length = math.sqrt(ex * ex + ey * ey)
    tx = ex / length
    ty = ey / length
    t = ((px - ax) * tx + (py - ay) * ty) / length
    return t, length, tx, ty


@njit(cache=True)
def segment_distance(px, py, ax, ay, bx, by):
    """Distance from p to the segment a-b and the clamped projection parameter."""
    t, length, tx, ty = _project(px, py, ax, ay, bx, by)
    tc = min(max(t, 0.0), 1.0)
    qx = ax + tc * length * tx
    qy = ay + tc * length * ty
    return math.sqrt((px - qx) ** 2 + (py - qy) ** 2), t


@njit(cache=True, inline="always")
def cell_grid(xmin, xmax, ymin, ymax, margin, cell_size, period):
    """The broad phase's grid over the vertices' box ``xmin..xmax, ymin..ymax``: its x and
    y origin, cells along x and y, and cell width along x (a periodic domain tiles one
    period exactly, with cells at least ``cell_size`` wide, from x = 0)."""
    xmin -= margin
    ymin -= margin
    span_x = 0.0 if period > 0.0 else (xmax + margin - xmin) / cell_size
    span_y = (ymax + margin - ymin) / cell_size
    if not (0.0 <= span_x < MAX_CELLS_SIDE and 0.0 <= span_y < MAX_CELLS_SIDE):
        # a box at infinity or NaN, or none (every vertex skipped: a blown-up run, which
        # the next history row names):
        # no cells, so no pair, rather than int() of it (INT64_MIN on a CPU, saturated on
        # a GPU) sizing the lists
        return 0.0, 0.0, 0, 0, cell_size
    if period > 0.0:
        xmin = 0.0
        nx = max(int(period / cell_size), 1)
        cell_x = period / nx
    else:
        nx = int(span_x) + 1
        cell_x = cell_size
    ny = int(span_y) + 1
    return xmin, ymin, nx, ny, cell_x


@njit(cache=True, inline="always")
def segment_cells(s, vert_pos, seg_a, seg_b, margin, cell_size, period, xmin, ymin, nx, ny,
                  cell_x):  # fmt: skip
    """The cells segment ``s`` is binned in: its box grown by ``margin``, as the ranges
    ``i0..i1`` along x (wrapped modulo ``nx`` when periodic) and ``j0..j1`` along y,
    inclusive (empty when ``j1 < j0``; empty too for a vertex at NaN or infinity, which a
    blown-up run can hold: ``int()`` of either is INT64_MIN on a CPU but 0 or saturated on
    a GPU, and for an empty grid, ``nx = 0``)."""
    a = seg_a[s]
    b = seg_b[s]
    total = vert_pos[a, 0] + vert_pos[a, 1] + vert_pos[b, 0] + vert_pos[b, 1]
    if not math.isfinite(total) or nx == 0:
        return 0, -1, 0, -1
    # (int: numba's CUDA target floors to a float)
    i0 = int(math.floor((min(vert_pos[a, 0], vert_pos[b, 0]) - margin - xmin) / cell_x))  # noqa: RUF046
    i1 = int(math.floor((max(vert_pos[a, 0], vert_pos[b, 0]) + margin - xmin) / cell_x))  # noqa: RUF046
    j0 = int((min(vert_pos[a, 1], vert_pos[b, 1]) - margin - ymin) / cell_size)
    j1 = int((max(vert_pos[a, 1], vert_pos[b, 1]) + margin - ymin) / cell_size)
    if period > 0.0:
        i1 = min(i1, i0 + nx - 1)  # a segment longer than the period: every cell
    else:
        i0 = max(i0, 0)
        i1 = min(i1, nx - 1)
    return i0, i1, max(j0, 0), min(j1, ny - 1)


@njit(cache=True)
def _bin_segments(vert_pos, seg_a, seg_b, margin, cell_size, period):
    """Cell lists of the segments (each in every cell its box, grown by ``margin``,
    overlaps, :func:`segment_cells`): the cells' start offsets into the segment list, the
    list, and the grid (:func:`cell_grid`)."""
    n_seg = seg_a.shape[0]
    xmin = np.inf
    ymin = np.inf
    xmax = -np.inf
    ymax = -np.inf
    for v in range(vert_pos.shape[0]):
        x = vert_pos[v, 0]
        y = vert_pos[v, 1]
        if not (math.isfinite(x) and math.isfinite(y)):
            continue  # (a blown-up run's vertex: its segments are binned nowhere)
        xmin = min(xmin, x)
        xmax = max(xmax, x)
        ymin = min(ymin, y)
        ymax = max(ymax, y)
    xmin, ymin, nx, ny, cell_x = cell_grid(xmin, xmax, ymin, ymax, margin, cell_size, period)
    periodic = period > 0.0
    count = np.zeros(nx * ny + 1, dtype=np.int64)
    cell_seg = np.empty(0, dtype=np.int64)
    for pass_ in range(2):
        if pass_ == 1:
            for c in range(nx * ny):
                count[c + 1] += count[c]
            fill = count[:-1].copy()
            cell_seg = np.empty(count[nx * ny], dtype=np.int64)
        for s in range(n_seg):
            i0, i1, j0, j1 = segment_cells(s, vert_pos, seg_a, seg_b, margin, cell_size,
                                           period, xmin, ymin, nx, ny, cell_x)  # fmt: skip
            for j in range(j0, j1 + 1):
                for ii in range(i0, i1 + 1):
                    i = ii % nx if periodic else ii
                    c = j * nx + i
                    if pass_ == 0:
                        count[c + 1] += 1
                    else:
                        cell_seg[fill[c]] = s
                        fill[c] += 1
    return count, cell_seg, xmin, ymin, nx, ny, cell_x


# most foreign bodies within the margin of one node that the broad phase keeps (a node's
# pairs are a handful; the scan's local arrays have this size)
MAX_LOCAL = 64


@njit(cache=True, inline="always")
def scan_node(
    n, node_pos, node_body, vert_pos, seg_a, seg_b, seg_body, margin, cell_size, period,
    count, cell_seg, xmin, ymin, nx, ny, cell_x, loc_body, loc_seg, loc_dist, loc_t,
    loc_shift,
):  # fmt: skip
    """The pairs of node ``n``: for each foreign body with a segment in the node's cell
    closer than ``margin``, its nearest such segment, written to ``loc_*[:k]`` sorted by
    body; returns ``k``.  ``loc_*`` hold :data:`MAX_LOCAL` entries (more bodies than that
    within the margin of one node cannot happen in a polygon assembly; they are skipped)."""
    periodic = period > 0.0
    reach = margin * (1.0 + 1e-6)
    px = node_pos[n, 0]
    py = node_pos[n, 1]
    if not (math.isfinite(px) and math.isfinite(py)) or nx == 0:
        return 0  # a node at NaN or infinity, or an empty grid (a blown-up run): nothing
    if periodic:
        i = int(math.floor(px / cell_x)) % nx  # noqa: RUF046 (a float on CUDA)
    else:
        i = int((px - xmin) / cell_size)
    j = int((py - ymin) / cell_size)
    if i < 0 or j < 0 or i >= nx or j >= ny:
        return 0
    c = j * nx + i
    own = node_body[n]
    n_loc = 0
    for k in range(count[c], count[c + 1]):
        s = cell_seg[k]
        body = seg_body[s]
        if body == own:
            continue
        a = seg_a[s]
        b = seg_b[s]
        ax = vert_pos[a, 0]
        ay = vert_pos[a, 1]
        bx = vert_pos[b, 0]
        by = vert_pos[b, 1]
        # the segment's box grown by the margin and a part in 1e6 of it (above the
        # round-off of either test while the margin exceeds 1e-10 of the coordinates;
        # the scenes' margins are 1e-4 of them or more): a node outside it is farther
        # than the margin from every point of the segment, which the distance below
        # would find (four comparisons instead of a square root and two divisions:
        # 3 in 4 of a cell's foreign segments are out of reach at the S45)
        if py - max(ay, by) > reach or min(ay, by) - py > reach:
            continue
        shift = 0.0
        if periodic:
            shift = period * math.floor((0.5 * (ax + bx) - px) / period + 0.5)
        if px + shift - max(ax, bx) > reach or min(ax, bx) - (px + shift) > reach:
            continue
        dist, t = segment_distance(px + shift, py, ax, ay, bx, by)
        if not (dist < margin):  # (a NaN distance too: a GPU divides a zero length to NaN)
            continue
        slot = -1
        for m in range(n_loc):
            if loc_body[m] == body:
                slot = m
                break
        if slot < 0:
            if n_loc == MAX_LOCAL:
                continue
            slot = n_loc
            n_loc += 1
            loc_body[slot] = body
            loc_dist[slot] = np.inf
        # ties (a node at a shared vertex) go to the lower segment id: deterministic, and
        # the same whatever the order of the cell's list
        if dist < loc_dist[slot] or (dist == loc_dist[slot] and s < loc_seg[slot]):
            loc_dist[slot] = dist
            loc_seg[slot] = s
            loc_t[slot] = t
            loc_shift[slot] = shift
    # the node's pairs by partner body (insertion sort of a handful): the list comes out
    # sorted by key (node, body), as the contact history keeps it
    for m in range(1, n_loc):
        k = m
        while k > 0 and loc_body[k - 1] > loc_body[k]:
            loc_body[k - 1], loc_body[k] = loc_body[k], loc_body[k - 1]
            loc_seg[k - 1], loc_seg[k] = loc_seg[k], loc_seg[k - 1]
            loc_dist[k - 1], loc_dist[k] = loc_dist[k], loc_dist[k - 1]
            loc_t[k - 1], loc_t[k] = loc_t[k], loc_t[k - 1]
            loc_shift[k - 1], loc_shift[k] = loc_shift[k], loc_shift[k - 1]
            k -= 1
    return n_loc


@njit(cache=True)
def _scan_nodes(
    n0, n1, node_pos, node_body, vert_pos, seg_a, seg_b, seg_body, margin, cell_size, period,
    count, cell_seg, xmin, ymin, nx, ny, cell_x, out_node, out_body, out_seg, out_t,
    out_shift, o0, o1,
):  # fmt: skip
    """The pairs of nodes ``n0:n1`` (:func:`scan_node`), written to ``out_*[o0:o1]``;
    returns how many there are (more than ``o1 - o0`` on overflow: the rest are not
    written)."""
    return _scan_nodes_into(
        n0, n1, node_pos, node_body, vert_pos, seg_a, seg_b, seg_body, margin, cell_size,
        period, count, cell_seg, xmin, ymin, nx, ny, cell_x,
        (out_node, out_body, out_seg), (out_t, out_shift), o0, o1,
        (np.empty(MAX_LOCAL, dtype=np.int64), np.empty(MAX_LOCAL, dtype=np.int64)),
        (np.empty(MAX_LOCAL), np.empty(MAX_LOCAL), np.zeros(MAX_LOCAL)),
    )  # fmt: skip


# _nrt=False: no reference counting of the arrays handed to the inlined scan_node for every
# node (see contact_forces)
@njit(cache=True, _nrt=False)
def _scan_nodes_into(
    n0, n1, node_pos, node_body, vert_pos, seg_a, seg_b, seg_body, margin, cell_size, period,
    count, cell_seg, xmin, ymin, nx, ny, cell_x, out_i, out_f, o0, o1, loc_i, loc_f,
):  # fmt: skip
    out_node, out_body, out_seg = out_i
    out_t, out_shift = out_f
    loc_body, loc_seg = loc_i
    loc_dist, loc_t, loc_shift = loc_f
    found = 0
    if n0 < 0:  # (with the count from 0: LLVM knows n >= 0, see scatter_node_range)
        return 0
    for n_ in range(n1 - n0):
        n = n0 + n_
        n_loc = scan_node(
            n, node_pos, node_body, vert_pos, seg_a, seg_b, seg_body, margin, cell_size,
            period, count, cell_seg, xmin, ymin, nx, ny, cell_x, loc_body, loc_seg, loc_dist,
            loc_t, loc_shift,
        )  # fmt: skip
        for m in range(n_loc):
            if o0 + found < o1:
                out_node[o0 + found] = n
                out_body[o0 + found] = loc_body[m]
                out_seg[o0 + found] = loc_seg[m]
                out_t[o0 + found] = loc_t[m]
                out_shift[o0 + found] = loc_shift[m]
            found += 1
    return found


@njit(cache=True)
def broad_phase(
    node_pos,
    node_body,
    vert_pos,
    seg_a,
    seg_b,
    seg_body,
    margin,
    cell_size,
    out_node,
    out_body,
    out_seg,
    out_t,
    out_shift,
    period,
):
    """Every (node, foreign body) pair closer than ``margin``, with the nearest segment.

    Segments are binned (cell lists) over the cells their bounding box, grown by
    ``margin``, overlaps; each node then scans its own cell.  Pairs are written up to the
    capacity of the ``out_*`` arrays; the return value is the number found, which exceeds
    the capacity on overflow (the caller reallocates and calls again: nothing is dropped).

    ``period`` > 0 makes the domain periodic along x with that length [m]: positions are
    not wrapped (bodies keep contiguous coordinates), the cells are, and each pair gets the
    shift ``k * period`` (written to ``out_shift``) that puts the node nearest to the
    segment's image; a node sees one image of each body, the nearest.
    """
    bins = _bin_segments(vert_pos, seg_a, seg_b, margin, cell_size, period)
    return _scan_nodes(
        0, node_pos.shape[0], node_pos, node_body, vert_pos, seg_a, seg_b, seg_body, margin,
        cell_size, period, *bins, out_node, out_body, out_seg, out_t, out_shift, 0,
        out_node.shape[0],
    )  # fmt: skip


@njit(cache=True, parallel=PRANGE_ONLY)
def broad_phase_parallel(
    node_pos, node_body, vert_pos, seg_a, seg_b, seg_body, margin, cell_size, out_node,
    out_body, out_seg, out_t, out_shift, period, n_jobs,
):  # fmt: skip
    """:func:`broad_phase` with the nodes scanned in ``n_jobs`` ranges on numba's threads:
    the same pairs in the same order.  Each range writes into its share of the capacity,
    then the shares are closed up in order.  On overflow (a share too small, even if the
    total would fit) it returns ``max(n_jobs * (largest + 1), capacity + 1)``, with
    ``largest`` the largest range's count: above the capacity, and enough for every share
    once the caller has reallocated."""
    bins = _bin_segments(vert_pos, seg_a, seg_b, margin, cell_size, period)
    n_nodes = node_pos.shape[0]
    capacity = out_node.shape[0]
    found = np.zeros(n_jobs, np.int64)
    for job in prange(n_jobs):
        found[job] = _scan_nodes(
            job * n_nodes // n_jobs, (job + 1) * n_nodes // n_jobs, node_pos, node_body,
            vert_pos, seg_a, seg_b, seg_body, margin, cell_size, period, *bins, out_node,
            out_body, out_seg, out_t, out_shift, job * capacity // n_jobs,
            (job + 1) * capacity // n_jobs,
        )  # fmt: skip
    largest = 0
    overflow = False
    for job in range(n_jobs):
        largest = max(largest, found[job])
        overflow |= found[job] > (job + 1) * capacity // n_jobs - job * capacity // n_jobs
    if overflow:
        return max(n_jobs * (largest + 1), capacity + 1)
    total = 0
    for job in range(n_jobs):
        src = job * capacity // n_jobs
        for k in range(found[job]):  # to lower indices, in order: never over unread pairs
            out_node[total + k] = out_node[src + k]
            out_body[total + k] = out_body[src + k]
            out_seg[total + k] = out_seg[src + k]
            out_t[total + k] = out_t[src + k]
            out_shift[total + k] = out_shift[src + k]
        total += found[job]
    return total


@njit(cache=True)
def match_sorted(keys, old_keys):
    """For each of the sorted, distinct ``keys``, the index of the equal entry of the
    sorted, distinct ``old_keys`` (-1: none), by one walk along both lists."""
    match = np.full(keys.shape[0], -1, np.int64)
    j = 0
    for i in range(keys.shape[0]):
        while j < old_keys.shape[0] and old_keys[j] < keys[i]:
            j += 1
        if j < old_keys.shape[0] and old_keys[j] == keys[i]:
            match[i] = j
    return match


@njit(cache=True)
def count_missing_sorted(keys, sorted_keys):
    """How many of the sorted ``keys`` are not in the sorted ``sorted_keys``: one walk
    along both lists (:func:`~labquake.solver.contact.history.count_missing` for keys in
    any order)."""
    missing = 0
    j = 0
    for i in range(keys.shape[0]):
        while j < sorted_keys.shape[0] and sorted_keys[j] < keys[i]:
            j += 1
        if j == sorted_keys.shape[0] or sorted_keys[j] != keys[i]:
            missing += 1
    return missing


# (not inlined: a call of more than 30 arguments is a *args call in Python's bytecode,
# which numba cannot inline; it runs for new pairs only)
@njit(cache=True, error_model="numpy")
def init_fresh_row(
    i, out_node, out_body, out_seg, out_shift, node_pos, vert_pos, seg_a, seg_b, node_weight,
    node_body, body_kind, kinds, d_lim, bond_tol, cohesive_share, c_node, c_body, c_seg,
    c_shift, c_t, c_dn, c_dt, c_pn, c_pt, c_slip, c_dmax, c_law, c_w, c_damage, c_lost,
    c_bonded,
):  # fmt: skip
    """The fresh state of pair ``i`` (see :func:`init_fresh_contacts`), in row ``i``."""
    grain, continuum, membrane, plate = kinds[0], kinds[1], kinds[2], kinds[3]
    node = out_node[i]
    body = out_body[i]
    seg = out_seg[i]
    shift = out_shift[i]
    c_node[i] = node
    c_body[i] = body
    c_seg[i] = seg
    c_shift[i] = shift
    px = node_pos[node, 0] + shift
    py = node_pos[node, 1]
    ax = vert_pos[seg_a[seg], 0]
    ay = vert_pos[seg_a[seg], 1]
    bx = vert_pos[seg_b[seg], 0]
    by = vert_pos[seg_b[seg], 1]
    length = math.hypot(bx - ax, by - ay)
    tx = (bx - ax) / length
    ty = (by - ay) / length
    rx = px - ax
    ry = py - ay
    t = (rx * tx + ry * ty) / length
    dn = rx * ty - ry * tx
    if t < 0.0:
        dn = math.hypot(rx, ry)
    elif t > 1.0:
        dn = math.hypot(px - bx, py - by)
    c_t[i] = t
    c_dn[i] = dn
    c_dt[i] = 0.0
    c_pn[i] = 0.0
    c_pt[i] = 0.0
    c_slip[i] = 0.0
    c_dmax[i] = d_lim
    k_node = body_kind[node_body[node]]
    k_partner = body_kind[body]
    is_membrane = k_node == membrane or k_partner == membrane
    is_plate = k_partner == plate
    is_block = k_node == continuum and k_partner == continuum
    wall = is_membrane or is_plate or is_block
    if is_membrane:
        c_law[i] = LAW_MEMBRANE
    elif is_plate:
        c_law[i] = LAW_WALL
    elif is_block:
        c_law[i] = LAW_BLOCK
    else:
        c_law[i] = LAW_CZM
    if is_plate:
        c_w[i] = node_weight[node]
    elif k_node == grain and k_partner == grain:
        c_w[i] = cohesive_share * node_weight[node]
    else:
        c_w[i] = 0.5 * node_weight[node]
    bond = not wall and bond_tol >= 0.0 and abs(dn) <= bond_tol and t >= 0.0 and t <= 1.0
    tie = bond and ((k_node == grain and k_partner == continuum)
                    or (k_node == continuum and k_partner == grain))  # fmt: skip
    if tie:
        c_law[i] = LAW_TIE
    c_damage[i] = 0.0 if bond else 1.0
    c_lost[i] = 0 if bond or wall else 1
    c_bonded[i] = 1 if bond and not tie else 0


@njit(cache=True, error_model="numpy")
def init_fresh_contacts(
    match, out_node, out_body, out_seg, out_shift, node_pos, vert_pos, seg_a, seg_b,
    node_weight, node_body, body_kind, kinds, d_lim, bond_tol, cohesive_share, c_node, c_body,
    c_seg, c_shift, c_t, c_dn, c_dt, c_pn, c_pt, c_slip, c_dmax, c_law, c_w, c_damage, c_lost,
    c_bonded,
):  # fmt: skip
    """The state of the pairs a rebuild found that the old list did not hold (``match``
    -1), written to the same rows of the new list; returns how many there are.

    Gaps as the force kernel measures them (beyond a segment's end, the distance to its
    end vertex; the reference is ``history._gaps``, the same bits); law and weight from
    the two bodies' kinds (``kinds``: the codes of grain, continuum, membrane and plate):
    membranes and plates frictional, continuum against continuum frictional (``LAW_BLOCK``),
    anything else cohesive; a pair between two bodies that both carry nodes is seen from
    both sides, so it takes half its node's tributary length, except a pair of two grains,
    which takes ``cohesive_share`` of it (1: each side applies the whole law, as a code
    applying it per body does; 0.5: the sides share it).  With ``bond_tol`` >= 0 (the
    start of a run) a cohesive pair whose node projects inside the segment within
    ``bond_tol`` of it is an intact bond (a tie between a grain and a continuum);
    otherwise cohesive pairs are born lost, contacts that start broken when they touch."""
    fresh = 0
    for i in range(match.shape[0]):
        if match[i] < 0:
            fresh += 1
            init_fresh_row(
                i, out_node, out_body, out_seg, out_shift, node_pos, vert_pos, seg_a, seg_b,
                node_weight, node_body, body_kind, kinds, d_lim, bond_tol, cohesive_share,
                c_node, c_body, c_seg, c_shift, c_t, c_dn, c_dt, c_pn, c_pt, c_slip, c_dmax,
                c_law, c_w, c_damage, c_lost, c_bonded,
            )  # fmt: skip
    return fresh


@njit(cache=True)
def take_matched(dst, src, match):
    """``dst[i] = src[match[i]]`` where ``match[i] >= 0``: a kept contact's state, in one
    pass (no index arrays, no temporaries)."""
    for i in range(match.shape[0]):
        if match[i] >= 0:
            dst[i] = src[match[i]]


@njit(cache=True)
def compact(a, stay):
    """``a[:len(stay)] = a[stay]`` in place, for increasing ``stay`` (each entry moves down
    or stays): one pass, no temporary."""
    for j in range(stay.shape[0]):
        a[j] = a[stay[j]]


@njit(cache=True)
def convex_rigid_bodies(vert_pos, vert_point, seg_a, seg_b, seg_next, seg_body, n_bodies):
    """Whether each body's contour is a closed convex polygon of rigid vertices: every
    segment's next one exists and turns left, or goes straight, at their shared corner
    (contours run counter-clockwise with their outward normal on the right), and the turns
    add up to one full turn (a star's turn twice or more).  Any deformable vertex, open
    end or right turn, however small, makes a body non-convex."""
    convex = np.ones(n_bodies, np.bool_)
    turn = np.zeros(n_bodies)
    for s in range(seg_a.shape[0]):
        body = seg_body[s]
        a = seg_a[s]
        b = seg_b[s]
        if vert_point[a] >= 0 or vert_point[b] >= 0 or seg_next[s] < 0:
            convex[body] = False
            continue
        c = seg_b[seg_next[s]]
        ex = vert_pos[b, 0] - vert_pos[a, 0]
        ey = vert_pos[b, 1] - vert_pos[a, 1]
        fx = vert_pos[c, 0] - vert_pos[b, 0]
        fy = vert_pos[c, 1] - vert_pos[b, 1]
        cross = ex * fy - ey * fx
        if cross < 0.0:
            convex[body] = False
        turn[body] += math.atan2(cross, ex * fx + ey * fy)
    for body in range(n_bodies):
        if convex[body] and abs(turn[body] - 2.0 * math.pi) > 1e-6:
            convex[body] = False
    return convex


@njit(cache=True, inline="always", error_model="numpy")
def separation_row(i, node_pos, vert_pos, seg_a, seg_b, seg_next, seg_prev, c_node, c_seg,
                   c_shift):  # fmt: skip
    """:func:`separation_bound` of contact ``i``."""
    n = c_node[i]
    px = node_pos[n, 0] + c_shift[i]
    py = node_pos[n, 1]
    j = c_seg[i]
    jn = seg_next[j]
    jp = seg_prev[j]
    t, g, _, _, _, _ = _frame(px, py, vert_pos, seg_a[j], seg_b[j])
    tn, gn, _, _, _, _ = _frame(px, py, vert_pos, seg_a[jn], seg_b[jn])
    tp, gp, _, _, _, _ = _frame(px, py, vert_pos, seg_a[jp], seg_b[jp])
    if t >= 0.0 and t <= 1.0:
        bound = g
    elif t > 1.0 and tn < 0.0:
        bound = math.hypot(px - vert_pos[seg_b[j], 0], py - vert_pos[seg_b[j], 1])
    elif t < 0.0 and tp > 1.0:
        bound = math.hypot(px - vert_pos[seg_a[j], 0], py - vert_pos[seg_a[j], 1])
    else:
        bound = max(g, gn, gp)
    return bound


@njit(cache=True, error_model="numpy")
def separation_bound(node_pos, vert_pos, seg_a, seg_b, seg_next, seg_prev, c_node, c_seg,
                     c_shift, n_contacts):  # fmt: skip
    """A lower bound of the distance from each contact's node to its partner's polygon [m],
    valid where the partner is convex (:func:`convex_rigid_bodies`), from the contact's
    segment j and its two neighbours: exact in j's slab outside the partner (the gap to j's
    line, when the node projects on j; inside, a bound <= 0) and in the wedge beyond
    either end of j (the distance to that corner,
    when the node projects beyond j and before the next segment, or the mirror), elsewhere
    the largest gap to the three lines (a convex polygon lies inside each of its lines, and
    a gap to a line is 1-Lipschitz).  Negative or zero: the node may be inside."""
    out = np.empty(n_contacts)
    _separation_into(out, node_pos, vert_pos, seg_a, seg_b, seg_next, seg_prev, c_node, c_seg,
                     c_shift, n_contacts)  # fmt: skip
    return out


# _nrt=False: see _scan_nodes_into
@njit(cache=True, error_model="numpy", _nrt=False)
def _separation_into(out, node_pos, vert_pos, seg_a, seg_b, seg_next, seg_prev, c_node, c_seg,
                     c_shift, n_contacts):  # fmt: skip
    for i in range(n_contacts):
        out[i] = separation_row(i, node_pos, vert_pos, seg_a, seg_b, seg_next, seg_prev,
                                c_node, c_seg, c_shift)  # fmt: skip


@njit(cache=True, error_model="numpy")
def _wall_law(dn, dt, k, mu, slip):
    """Frictional contact without cohesion (plates): penalty k, Coulomb friction mu."""
    if dn >= 0.0:
        return 0.0, 0.0, dt, 0.0, 0.0
    p_n = -k * dn
    trial = k * (dt - slip)
    cap = mu * p_n
    k_t = k
    if abs(trial) > cap:
        if trial > 0.0:
            slip = dt - cap / k
        else:
            slip = dt + cap / k
        k_t = 0.0
    return p_n, -k * (dt - slip), slip, k, k_t


@njit(cache=True)
def damping_coefficient(gamma, m_eff, k, w, node_w):
    """Viscous coefficient [N s/m] of one contact of stiffness ``k`` [Pa/m] and weight ``w``
    [m] at a node of tributary length ``node_w`` [m].

    docs/physics.md: γ times the critical damping of the node's spring k node_w on the mass
    m_eff, for the interface as a whole.  A two-sided interface (w = node_w / 2 on each
    side) shares it in proportion to the weight, w / node_w, as it shares the stiffness:
    taking the square root of the halved stiffness instead gave each side 1/√2 of it and
    the interface √2 γ.
    """
    return (w / node_w) * 2.0 * gamma * math.sqrt(m_eff * k * node_w)


@njit(cache=True, inline="always", error_model="numpy")
def _frame(px, py, vert_pos, a, b):
    """The node p in the frame of the segment a-b, with one square root and one division:
    projection parameter t, signed gap g along the right-hand normal (ty, -tx) (the
    contact's normal gap, opening > 0), length, its inverse and the unit tangent."""
    # unsigned indices: numba wraps a negative signed index on every access (a[i] reads
    # a[i + len] for i < 0), an unsigned one cannot be negative (see contact_forces)
    ua = np.uint64(a)
    ub = np.uint64(b)
    ax = vert_pos[ua, 0]
    ay = vert_pos[ua, 1]
    ex = vert_pos[ub, 0] - ax
    ey = vert_pos[ub, 1] - ay
    l2 = ex * ex + ey * ey
    inv = 1.0 / math.sqrt(l2)
    tx = ex * inv
    ty = ey * inv
    rx = px - ax
    ry = py - ay
    return (rx * tx + ry * ty) * inv, rx * ty - ry * tx, l2 * inv, inv, tx, ty


@njit(cache=True, inline="always", error_model="numpy")
def _walk(px, py, j, t_old, vert_pos, seg_a, seg_b, seg_next, seg_prev, seg_corner):
    """Segment of the partner contour the node projects on, after walking from ``j``.

    Returns the segment, the projection parameter t on it, the node's signed gap to its
    line, its length and inverse length, the path travelled along the contour [m] since
    the parameter ``t_old`` on ``j`` (for δ_t), whether the walk hit its limit, and the
    segment's unit tangent (the caller need not project again).

    Along the contour, a node hands over to the neighbour it projects on at once when it
    is outside either line; when it penetrates both it waits until the neighbour's line
    is at least as near, so that the normal gap, hence the stored energy, is continuous
    through the handover.

    ``seg_corner[j]`` bounds tan(φ/2) of the turns φ at the start and end corners of ``j``
    (inf where a switch cannot be excluded): a node at depth d below ``j`` at a distance s
    from a convex corner is nearer the neighbouring face only beyond the bisector,
    s < d tan(φ/2), so a node farther from both corners keeps ``j`` and the neighbour
    faces' gaps need not be computed (the same result, cheaper).
    """
    path = 0.0
    walked = 0
    stuck = False
    while True:
        t, g, length, inv, tx, ty = _frame(px, py, vert_pos, seg_a[j], seg_b[j])
        if t >= 0.0 and t <= 1.0:
            break
        if walked >= 64:
            stuck = True
            break
        if t > 1.0:
            jn = seg_next[j]
            if jn < 0:
                break  # end of an open contour
            tn, gn, _, _, _, _ = _frame(px, py, vert_pos, seg_a[jn], seg_b[jn])
            if tn < 0.0:
                break  # beyond a convex corner: stay on the extended segment
            if g < 0.0 and gn < 0.0 and gn < g:
                break  # penetrated: wait for the bisector, where the gap is continuous
            path += (1.0 - t_old) * length
            t_old = 0.0
            j = jn
        else:
            jp = seg_prev[j]
            if jp < 0:
                break
            tp, gp, _, _, _, _ = _frame(px, py, vert_pos, seg_a[jp], seg_b[jp])
            if tp > 1.0:
                break
            if g < 0.0 and gp < 0.0 and gp < g:
                break
            path += (0.0 - t_old) * length
            t_old = 1.0
            j = jp
        walked += 1
    # a penetrating node follows the nearest face of the partner: near a convex corner
    # that face changes on the bisector, before the projection leaves the segment,
    # and switching there keeps the normal gap (and the stored energy) continuous
    for k in range(4):
        if g >= 0.0:
            break
        if k == 0 and t >= 0.0 and t <= 1.0:
            depth = -g
            if (1.0 - t) * length > depth * seg_corner[j, 1] and t * length > depth * seg_corner[
                j, 0
            ]:
                break
        jn = seg_next[j]
        jp = seg_prev[j]
        gn = 1.0
        gp = 1.0
        tn = tp = ln = lp = invn = invp = txn = tyn = txp = typ = 0.0
        if jn >= 0:
            tn, gn, ln, invn, txn, tyn = _frame(px, py, vert_pos, seg_a[jn], seg_b[jn])
        if jp >= 0:
            tp, gp, lp, invp, txp, typ = _frame(px, py, vert_pos, seg_a[jp], seg_b[jp])
        # switch only onto a face the node projects on: at a real corner the bisector
        # lies over both faces, while along a nearly straight chain (a membrane) the
        # neighbour's line passes close to the node far from that neighbour
        if gn > g and gn < 0.0 and gn >= gp:
            if tn < 0.0 and t <= 1.0:
                break
            # along j to its end, then along jn (tn < 0: the node is short of jn)
            path += (1.0 - t_old) * length + tn * ln
            j = jn
            t, g, length, inv, tx, ty = tn, gn, ln, invn, txn, tyn
            t_old = tn
        elif gp > g and gp < 0.0:
            if tp > 1.0 and t >= 0.0:
                break
            path += (0.0 - t_old) * length - (1.0 - tp) * lp
            j = jp
            t, g, length, inv, tx, ty = tp, gp, lp, invp, txp, typ
            t_old = tp
        else:
            break
    return j, t, g, length, inv, path + (t - t_old) * length, stuck, tx, ty


@njit(cache=True, inline="always", error_model="numpy")
def contact_update(i, nodes, verts, segs, state, law, c_damp, split, energy):
    """Update contact ``i`` (walk, gaps, law, state) and return what it sends.

    ``nodes`` is ``(node_pos, node_vel, node_invm, node_w)``, ``verts`` ``(vert_pos,
    vert_vel, vert_invm)``, ``segs`` ``(seg_a, seg_b, seg_next, seg_prev, seg_corner)`` and
    ``state`` the contacts' arrays ``(c_node, c_seg, c_t, c_dn, c_dt, c_pn, c_pt, c_damage,
    c_dmax, c_slip, c_lost, c_law, c_w, c_shift)``, as :func:`contact_forces` takes them one
    by one (grouped, the call stays under the 30 arguments beyond which Python passes them
    as ``*args``, which numba cannot inline).

    The one per-contact step of every contact kernel: the serial :func:`contact_forces`,
    the threaded one (:mod:`~labquake.solver.contact._kernels_parallel`) and the CUDA one
    (:mod:`~labquake.solver.contact._cuda_kernels`) call it and differ only in where they
    add its forces.  It writes the contact's state (``c_seg`` ... ``c_lost``, and its
    dashpot row of ``c_damp`` when ``split``) and returns

    ``(n, a, b, hit, law_row, dw, e_el, active, fx, fy, fdx, fdy, fa0, fa1, fa2, fa3, fb0,
    fb1, fb2, fb3)``:

    the node ``n`` and the partner segment's vertices ``a``, ``b`` (unsigned); whether the
    segment walk hit its limit; the contact's law row (its energy accumulator); the bond
    work increment ``dw`` of this step (the accumulators take ``-dw``) and the stored
    elastic energy ``e_el`` [J/m] (weighted; 0 unless ``energy``); whether it exerts a
    force at all (when not, the forces returned are 0 and need not be added); the elastic
    (``fx``, ``fy``) and damping (``fdx``, ``fdy``) forces on the node [N/m]; and the
    segment side's elastic x, y and damping x, y forces on ``a`` then ``b`` (the force at
    the projection point q plus the moment that carries it to the node, as a couple).
    """
    node_pos, node_vel, node_invm, node_w = nodes
    vert_pos, vert_vel, vert_invm = verts
    seg_a, seg_b, seg_next, seg_prev, seg_corner = segs
    (c_node, c_seg, c_t, c_dn, c_dt, c_pn, c_pt, c_damage, c_dmax, c_slip, c_lost, c_law, c_w,
     c_shift) = state  # fmt: skip
    if split:
        c_damp[i, 0] = 0.0
        c_damp[i, 1] = 0.0
    # the node and the segment's vertices as unsigned indices: numba wraps a negative
    # signed index on every access (a[i] reads a[i + len] for i < 0) unless LLVM can
    # prove it >= 0, which it cannot for an index loaded from memory; an unsigned one
    # needs no wrap (the same values; 3-10 % of the kernel, docs/solver.md)
    n = np.uint64(c_node[i])
    px = node_pos[n, 0] + c_shift[i]
    py = node_pos[n, 1]
    j, t, g, length, inv, path, hit, tx, ty = _walk(
        px, py, c_seg[i], c_t[i], vert_pos, seg_a, seg_b, seg_next, seg_prev, seg_corner
    )
    a = np.uint64(seg_a[j])
    b = np.uint64(seg_b[j])
    nx_ = ty
    ny_ = -tx
    cz = c_law[i] == LAW_CZM
    corner = False
    lose = False
    if t > 1.0 or t < 0.0:
        if cz and c_lost[i] != 0:
            # a lost cohesive contact measures its gap to the corner, inside or outside
            # the neighbouring face (whose frame it so need not compute: the walk's
            # neighbour check had done it once already)
            corner = True
        else:
            jx = seg_next[j] if t > 1.0 else seg_prev[j]
            outside = jx < 0
            if not outside:
                _, gx, _, _, _, _ = _frame(px, py, vert_pos, seg_a[jx], seg_b[jx])
                outside = gx >= 0.0
            if cz:
                # a live cohesive node that has left the partner beyond its convex
                # corner by more than δ_loss has no material in front of it: it is lost
                # (evaluated in this step's segment frame, so the work of the force
                # drop is the trapezoid of the last step), and then measures its gap
                # to the corner
                overshoot = ((t - 1.0) if t > 1.0 else -t) * length
                lose = outside and overshoot > law[0, 5]
            else:
                # a tie keeps its segment's extended frame, like a live cohesive bond
                corner = outside and c_law[i] != LAW_TIE
    if corner:
        # beyond a convex corner a lost cohesive contact, or a frictional one outside
        # the neighbouring face, is outside the partner: its gap is the distance to the
        # corner vertex, so that it cannot touch the extended line (a frictional node
        # there is carried by the neighbouring face or body instead).  Live cohesive
        # contacts keep the frame of their segment, extended (a smooth potential, hence
        # no spurious work while they slide around the corner), up to δ_loss beyond it.
        v = b if t > 1.0 else a
        path += ((1.0 if t > 1.0 else 0.0) - t) * length
        t = 1.0 if t > 1.0 else 0.0
        rx = px - vert_pos[v, 0]
        ry = py - vert_pos[v, 1]
        dn = math.sqrt(rx * rx + ry * ry)
        if dn > 0.0:
            nx_ = rx / dn
            ny_ = ry / dn
            tx = -ny_
            ty = nx_
    else:
        dn = g
    dt = c_dt[i] + path
    w = c_w[i]
    row = c_law[i]
    if lose:
        c_damage[i] = 1.0
        c_lost[i] = 1
        pn = pt = kn = kt = 0.0
        gamma = 0.0
        e_el = 0.0
    elif cz:
        pn, pt, dmg, dmax, slip, lost, kn, kt = czm_law(
            dn,
            dt,
            law[0, 0],
            law[0, 1],
            law[0, 2],
            law[0, 3],
            law[0, 4],
            law[0, 5],
            c_damage[i],
            c_dmax[i],
            c_slip[i],
            c_lost[i] != 0,
        )
        c_damage[i] = dmg
        c_dmax[i] = dmax
        c_slip[i] = slip
        c_lost[i] = 1 if lost else 0
        gamma = law[0, 6]
        e_el = 0.0
        if energy:
            e_el = czm_elastic_energy(
                dn, dt, law[0, 0], law[0, 1], law[0, 2], dmg, dmax, slip, lost
            )
    elif row == LAW_TIE:
        # the paper's "very highly cohesive law": the intact CZM branch without a limit
        kn = kt = law[row, 0]
        pn = -kn * dn
        pt = -kt * dt
        gamma = law[row, 2]
        e_el = 0.5 * kn * (dn * dn + dt * dt)
    else:
        k_w = law[row, 0]
        pn, pt, slip, kn, kt = _wall_law(dn, dt, k_w, law[row, 1], c_slip[i])
        c_slip[i] = slip
        gamma = law[row, 2]
        e_el = 0.0
        if dn < 0.0:
            e_el = 0.5 * k_w * (dt - slip) ** 2 + 0.5 * k_w * dn * dn
    dw = w * (0.5 * (pn + c_pn[i]) * (dn - c_dn[i]) + 0.5 * (pt + c_pt[i]) * (dt - c_dt[i]))
    c_seg[i] = j
    c_t[i] = t
    c_dn[i] = dn
    c_dt[i] = dt
    c_pn[i] = pn
    c_pt[i] = pt
    if pn == 0.0 and pt == 0.0 and kn == 0.0 and kt == 0.0:
        z = 0.0
        return n, a, b, hit, row, dw, w * e_el, False, z, z, z, z, z, z, z, z, z, z, z, z
    fx = w * (pn * nx_ + pt * tx)
    fy = w * (pn * ny_ + pt * ty)
    # the segment's material point under the node, q, and the segment's rotation rate
    # (exactly the body's for a rigid owner)
    tc = min(max(t, 0.0), 1.0)
    ex = vert_pos[b, 0] - vert_pos[a, 0]
    ey = vert_pos[b, 1] - vert_pos[a, 1]
    inv_l2 = inv * inv
    qx = vert_pos[a, 0] + tc * ex
    qy = vert_pos[a, 1] + tc * ey
    dvx = vert_vel[b, 0] - vert_vel[a, 0]
    dvy = vert_vel[b, 1] - vert_vel[a, 1]
    om = (ex * dvy - ey * dvx) * inv_l2
    rx = px - qx
    ry = py - qy
    # damping on the relative velocity of the node and the segment's material point at p
    vsx = (1.0 - tc) * vert_vel[a, 0] + tc * vert_vel[b, 0] - om * ry
    vsy = (1.0 - tc) * vert_vel[a, 1] + tc * vert_vel[b, 1] + om * rx
    vrx = node_vel[n, 0] - vsx
    vry = node_vel[n, 1] - vsy
    fdx = 0.0
    fdy = 0.0
    if gamma > 0.0:
        inv_m = node_invm[n] + (1.0 - tc) * vert_invm[a] + tc * vert_invm[b]
        if inv_m > 0.0:
            # damping_coefficient, 2 γ (w / node_w) sqrt(m_eff k node_w), written with
            # one division: 2 γ w sqrt(k m_eff / node_w)
            m_per_w = 1.0 / (inv_m * node_w[n])
            cn = 2.0 * gamma * w * math.sqrt(kn * m_per_w)
            # the same stiffness both ways (ties, sliding contacts): the same number
            ct = cn if kt == kn else 2.0 * gamma * w * math.sqrt(kt * m_per_w)
            if split:
                c_damp[i, 0] = cn
                c_damp[i, 1] = ct
                c_damp[i, 2] = nx_
                c_damp[i, 3] = ny_
            else:
                vn = vrx * nx_ + vry * ny_
                vt = vrx * tx + vry * ty
                fdx = -(cn * vn * nx_ + ct * vt * tx)
                fdy = -(cn * vn * ny_ + ct * vt * ty)
    # segment side: -f at q, plus the moment (p - q) x (-f) as the vertex couple
    # (-c, +c) along the segment's left normal (-e_y, e_x) / L, c = moment / L
    ce = -(rx * fy - ry * fx) * inv_l2
    cd = -(rx * fdy - ry * fdx) * inv_l2
    return (
        n, a, b, hit, row, dw, w * e_el, True, fx, fy, fdx, fdy,
        -(1.0 - tc) * fx + ce * ey, -(1.0 - tc) * fy - ce * ex,
        -(1.0 - tc) * fdx + cd * ey, -(1.0 - tc) * fdy - cd * ex,
        -tc * fx - ce * ey, -tc * fy + ce * ex, -tc * fdx - cd * ey, -tc * fdy + cd * ex,
    )  # fmt: skip


@njit(cache=True)
def group_sums(values, n, start):
    """``start`` plus the first ``n`` block sums ``values`` by groups of SUM_GROUP: each
    group summed in order from zero, the groups added to ``start`` in order (the order of
    every two-level sum, on the CPU and a device alike)."""
    total = start
    for g0 in range(0, n, SUM_GROUP):
        w = 0.0
        for b in range(g0, min(g0 + SUM_GROUP, n)):
            w += values[b]
        total += w
    return total


@njit(cache=True, inline="always")
def _add_sums(a, b):
    """Two tuples of the ACC_STRIP energy sums, added term by term."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2], a[3] + b[3], a[4] + b[4], a[5] + b[5],
            a[6] + b[6], a[7] + b[7], a[8] + b[8], a[9] + b[9])  # fmt: skip


@njit(cache=True, inline="always")
def add_energy(sums, row, dw, e_el):
    """One contact's bond work ``dw`` and elastic energy ``e_el`` added to the sums of its
    law ``row``: ``sums`` holds the bond work then the elastic energy of each law, in the
    order of their entries of the accumulator ``acc`` (``ACC_BOND + law``, ``ACC_ELASTIC +
    law``).  Scalars, not an array: the sums stay out of the loop's memory traffic."""
    bond_czm, bond_wall, bond_mem, bond_tie, bond_blk, el_czm, el_wall, el_mem, el_tie, el_blk = (
        sums
    )
    if row == LAW_CZM:
        bond_czm -= dw
        el_czm += e_el
    elif row == LAW_WALL:
        bond_wall -= dw
        el_wall += e_el
    elif row == LAW_MEMBRANE:
        bond_mem -= dw
        el_mem += e_el
    elif row == LAW_TIE:
        bond_tie -= dw
        el_tie += e_el
    else:
        bond_blk -= dw
        el_blk += e_el
    return (bond_czm, bond_wall, bond_mem, bond_tie, bond_blk,
            el_czm, el_wall, el_mem, el_tie, el_blk)  # fmt: skip


# _nrt=False: the kernel allocates nothing, and without numba's reference counting the
# arrays handed to the inlined segment walk are not incref'd and decref'd (atomic
# operations, six arrays) for every contact, which numba's pruning cannot remove across
# the walk's loops: 2.1x faster on a 1e4-grain assembly (docs/solver.md)
@njit(cache=True, error_model="numpy", _nrt=False)
def contact_forces(
    node_pos,
    node_vel,
    node_invm,
    node_w,
    vert_pos,
    vert_vel,
    vert_invm,
    seg_a,
    seg_b,
    seg_next,
    seg_prev,
    seg_corner,
    c_node,
    c_body,
    c_seg,
    c_t,
    c_dn,
    c_dt,
    c_pn,
    c_pt,
    c_damage,
    c_dmax,
    c_slip,
    c_lost,
    c_law,
    c_w,
    c_shift,
    n_contacts,
    law,
    c_damp,
    node_f,
    vert_f,
    acc,
    energy,
):
    """Update every contact (gaps, law, state) and scatter its forces to nodes and vertices.

    Parameters
    ----------
    node_pos, node_vel : ndarray of shape (n_nodes, 2)
        Current node positions [m] and velocities [m/s].
    node_invm : ndarray of shape (n_nodes,)
        Translational inverse mass at each node (interpolated from its own vertices).
    node_w : ndarray of shape (n_nodes,)
        Tributary length of each node [m] (for the damping of two-sided interfaces).
    c_shift : ndarray of shape (capacity,)
        x offset [m] added to each contact's node position: the periodic image of the node
        that faces the partner (0 without periodicity, see :func:`broad_phase`).
    vert_pos, vert_vel : ndarray of shape (n_vertices, 2)
        Current vertex positions and velocities.
    vert_invm : ndarray of shape (n_vertices,)
        Translational inverse mass of each vertex's owner [m/kg] (for the damping).
    law : ndarray of shape (N_LAWS, 8)
        Row 0 (CZM): k, p_lim, p_res, d_lim, d_res, d_loss, gamma, unused.
        Rows 1, 2, 4 (frictional: plates, membranes, continuum pairs): k, mu, gamma, unused...
        Row 3 (tie: linear and unbreakable in both directions): k, unused, gamma, unused...
    c_damp : ndarray of shape (capacity, >= 4) or (0, 4)
        Empty: the dashpots act here, as forces at the half-step velocity (explicit, the
        default).  Otherwise the contacts' damping is left to the exact pass after the
        step (:func:`~labquake.solver.integration._dynamics_kernels.damp_contacts`): each contact
        writes its normal and tangential dashpot coefficients [N s/m per m] and its unit
        normal (x, y) into its first 4 columns instead (coefficients 0: no dashpot), and no
        damping force.
    node_f, vert_f : ndarray of shape (n_nodes, 4), (n_vertices, 4)
        Output, zeroed here: elastic (columns 0-1) and damping (2-3) forces [N/m] on the
        nodes (node side; :func:`scatter_node_forces` hands them to the node's vertices) and
        on the vertices (segment side).  Contacts are sorted by node, so the node-side
        writes are sequential.
    acc : ndarray of shape (ACC_N,)
        Output: bond work this step (trapezoid in gap space) and stored elastic energy,
        by law [J/m] (the strip entry is left alone).
    energy : bool
        Whether to evaluate the stored elastic energies (a quarter of the kernel's time):
        without, their entries of ``acc`` are NaN.  The bond work, which the energy
        balance integrates, is always accumulated.  No default: numba types an omitted
        argument apart (``omitted(default=True)``, then ``Literal[bool](True)`` below), and
        a call from Python without it compiled the whole contact chain a second time.

    Returns
    -------
    int
        Number of contacts whose segment walk hit its limit (0 in sane runs).
    """
    node_f[:, :] = 0.0
    vert_f[:, :] = 0.0
    acc[:ACC_STRIP] = 0.0
    # the energies are summed over blocks of ENERGY_BLOCK contacts, the blocks by groups
    # of SUM_GROUP, then the groups in order: the parallel kernel sums blocks on its
    # threads and gets these bits
    sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    group = sums
    stuck = 0
    split = c_damp.shape[0] > 0
    nodes = (node_pos, node_vel, node_invm, node_w)
    verts = (vert_pos, vert_vel, vert_invm)
    segs = (seg_a, seg_b, seg_next, seg_prev, seg_corner)
    state = (c_node, c_seg, c_t, c_dn, c_dt, c_pn, c_pt, c_damage, c_dmax, c_slip, c_lost,
             c_law, c_w, c_shift)  # fmt: skip
    for i in range(n_contacts):
        (
            n, a, b, hit, row, dw, e_el, active, fx, fy, fdx, fdy,
            fa0, fa1, fa2, fa3, fb0, fb1, fb2, fb3,
        ) = contact_update(i, nodes, verts, segs, state, law, c_damp, split, energy)  # fmt: skip
        if hit:
            stuck += 1
        sums = add_energy(sums, row, dw, e_el)
        if i % ENERGY_BLOCK == ENERGY_BLOCK - 1 or i == n_contacts - 1:
            group = _add_sums(group, sums)
            sums = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
            if (i // ENERGY_BLOCK) % SUM_GROUP == SUM_GROUP - 1 or i == n_contacts - 1:
                for k in range(ACC_STRIP):
                    acc[k] += group[k]
                group = sums
        if not active:
            continue
        node_f[n, 0] += fx
        node_f[n, 1] += fy
        node_f[n, 2] += fdx
        node_f[n, 3] += fdy
        vert_f[a, 0] += fa0
        vert_f[a, 1] += fa1
        vert_f[b, 0] += fb0
        vert_f[b, 1] += fb1
        vert_f[a, 2] += fa2
        vert_f[a, 3] += fa3
        vert_f[b, 2] += fb2
        vert_f[b, 3] += fb3
    if not energy:
        acc[ACC_ELASTIC : ACC_ELASTIC + N_LAWS] = np.nan
    return stuck


@njit(cache=True)
def scatter_node_forces(node_va, node_vb, node_xi, node_f, vert_f):
    """Node forces to the two vertices of each node's own segment (1 - ξ, ξ)."""
    # (np.int64: a literal 0 would compile the range twice, see _dynamics_kernels._ZERO)
    scatter_node_range(np.int64(0), node_va.shape[0], node_va, node_vb, node_xi, node_f, vert_f)


@njit(cache=True)
def scatter_node_range(n0, n1, node_va, node_vb, node_xi, node_f, vert_f):
    """:func:`scatter_node_forces` for the nodes ``n0:n1``."""
    # counted from 0 after a test of n0's sign, LLVM proves n >= 0 and drops the negative-
    # index wrap of every [n], as in the threaded contact kernel's ranges
    if n0 < 0:
        return
    for k in range(n1 - n0):
        n = n0 + k
        a = node_va[n]
        b = node_vb[n]
        xi = node_xi[n]
        for d in range(4):
            vert_f[a, d] += (1.0 - xi) * node_f[n, d]
            vert_f[b, d] += xi * node_f[n, d]
