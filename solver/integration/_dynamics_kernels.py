"""Numba kernels of the explicit dynamics (velocity Verlet) and its bookkeeping.

Only ``@njit(cache=True)`` functions live here; :mod:`labquake.solver.integration.dynamics`
drives them.
Degrees of freedom: ``(x, y, theta)`` per rigid body (forces ``(f_x, f_y, torque)``) and
``(x, y)`` per deformable point (membrane strips, finite-element nodes).  Force categories
(axis 1 of ``body_fcat`` / ``point_fcat``): 0 contact elastic, 1 contact damping, 2
external (pressure), 3 global damping, 4 strip (membrane) elasticity, 5 finite-element
elasticity, 6 finite-element (Rayleigh) damping, 7 absorbing layers.
"""

import math
from collections import namedtuple

import numpy as np
from numba import njit, prange

from ..contact._kernels import (
    ACC_BOND,
    ACC_ELASTIC,
    ACC_FEM,
    ACC_STRIP,
    N_LAWS,
    PRANGE_ONLY,
    SUM_GROUP,
    contact_forces,
    damping_coefficient,
    group_sums,
    scatter_node_forces,
    scatter_node_range,
)
from ..contact._kernels_parallel import contact_forces_planned
from ..continuum._kernels import absorbing_forces, fem_forces
from . import _damping_kernels
from ._damping_kernels import damp_contacts
from ._station_kernels import sample_stations

N_CAT = 8
CAT_CONTACT = 0
CAT_DAMPING = 1
CAT_EXTERNAL = 2
CAT_GLOBAL = 3
CAT_STRIP = 4
CAT_FEM = 5
CAT_VISCOUS = 6
CAT_ABSORB = 7
# cos of the turn beyond 90 degrees over which a folded-back membrane segment loses its
# pressure (pressure_forces)
PRESSURE_RAMP = 0.1
# indices into the run accumulator ``work`` (cumulative, J/m); bond work of law L at L
W_BOND = 0
W_DAMPING = N_LAWS
W_GLOBAL_DAMPING = N_LAWS + 1
W_BOUNDARY = N_LAWS + 2
W_PRESSURE = N_LAWS + 3
W_CONTACT_BODY = N_LAWS + 4
W_STRIP_BODY = N_LAWS + 5
W_FEM_BODY = N_LAWS + 6  # work of the element forces on the points (= -change of strain energy)
W_VISCOUS = N_LAWS + 7  # dissipated by Rayleigh damping
W_ABSORB = N_LAWS + 8  # work of the absorbing forces on the points (-f . v)
W_ABSORB_REF = N_LAWS + 9  # f . v_ref of the absorbing forces: what the plates do through them
W_N = N_LAWS + 10
# the first row of a serial range (``_x_range(_ZERO, n, ...)``): a literal 0 would type as
# numba's Literal[int](0), unlike the threaded ranges' int64 rows, and compile every range
# kernel twice; an np.int64 global types as int64
_ZERO = np.int64(0)
assert (_damping_kernels.W_DAMPING, _damping_kernels.W_BOUNDARY) == (W_DAMPING, W_BOUNDARY)


# -- the kernels' arguments, grouped and named ----------------------------------------------
# run_steps and compute_forces take these named tuples (built by name in
# :meth:`~labquake.solver.integration.dynamics.Simulation.kernel_groups`), not some hundred
# positional arrays whose order only the signature knows; numba types each group once.
Bodies = namedtuple("Bodies", ["q", "v", "invm", "q_ref", "radius"])
Points = namedtuple("Points", ["q", "v", "invm", "invm2", "q_ref"])
Geometry = namedtuple("Geometry", [
    "vert_body", "vert_local", "vert_point", "vert_pos", "vert_vel", "vert_invm", "node_va",
    "node_vb", "node_xi", "node_pos", "node_vel", "node_invm", "node_w", "seg_a", "seg_b",
    "seg_next", "seg_prev", "seg_corner",
])  # fmt: skip
Strips = namedtuple("Strips", ["a", "b", "l0", "ea"])
Contacts = namedtuple("Contacts", [
    "node", "body", "seg", "t", "dn", "dt", "pn", "pt", "damage", "dmax", "slip", "lost", "law",
    "w", "shift", "n", "laws", "damp",
])  # fmt: skip
Loads = namedtuple("Loads", ["press_seg", "press_p", "global_damping"])
Buffers = namedtuple("Buffers", ["node_f", "vert_f", "acc"])
Elements = namedtuple("Elements", ["tri", "dndx", "area", "lam", "mu", "beta", "corotational"])
Absorbing = namedtuple("Absorbing", ["alpha", "dashpot", "vref", "vref_src"])
Threads = namedtuple("Threads", [
    "rec", "parallel", "node_cuts", "vert_cuts", "chunk_start", "chunk_straddle",
    "scratch_start", "scratch",
])  # fmt: skip
Groups = namedtuple("Groups", [
    "ptr", "points", "free", "point_group", "group_invm", "node_body", "body_rigid",
])  # fmt: skip
Servo = namedtuple("Servo", ["points", "params"])
Stations = namedtuple("Stations", [
    "every", "ref_q", "origin", "lower_a", "lower_b", "lower_xi", "lower_chain", "upper_chain",
    "upper_j", "adj_ptr", "adj_tri", "adj_w", "weights", "period", "rate", "slip", "normal",
    "shear", "time", "theta", "mu", "count",
])  # fmt: skip


@njit(cache=True)
def _update_vertices_range(
    i0, i1, body_q, body_v, body_invm, vert_body, vert_local, vert_point, point_q, point_v,
    point_invm, vert_pos, vert_vel, vert_invm,
):  # fmt: skip
    # the rotation of a body once for its run of vertices (they are numbered body after
    # body), not once per vertex: the same values, a sixth of the cos and sin calls
    last = -1
    c = s = 0.0
    if i0 < 0:  # (with the count from 0: LLVM knows i >= 0, see _update_nodes_range)
        return
    for k in range(i1 - i0):
        i = i0 + k
        p = vert_point[i]
        if p >= 0:
            vert_pos[i, 0] = point_q[p, 0]
            vert_pos[i, 1] = point_q[p, 1]
            vert_vel[i, 0] = point_v[p, 0]
            vert_vel[i, 1] = point_v[p, 1]
            vert_invm[i] = point_invm[p]
            continue
        b = vert_body[i]
        if b != last:
            c = math.cos(body_q[b, 2])
            s = math.sin(body_q[b, 2])
            last = b
        rx = c * vert_local[i, 0] - s * vert_local[i, 1]
        ry = s * vert_local[i, 0] + c * vert_local[i, 1]
        vert_pos[i, 0] = body_q[b, 0] + rx
        vert_pos[i, 1] = body_q[b, 1] + ry
        vert_vel[i, 0] = body_v[b, 0] - body_v[b, 2] * ry
        vert_vel[i, 1] = body_v[b, 1] + body_v[b, 2] * rx
        vert_invm[i] = body_invm[b, 0]


@njit(cache=True, parallel=PRANGE_ONLY)
def update_vertices(
    body_q, body_v, body_invm, vert_body, vert_local, vert_point, point_q, point_v, point_invm,
    vert_pos, vert_vel, vert_invm, n_jobs,
):  # fmt: skip
    """World position, velocity and owner's translational inverse mass of every vertex, in
    ``n_jobs`` ranges on numba's threads (0: one range, serial; a pure map, so the same
    bits either way)."""
    n = vert_body.shape[0]
    if n_jobs == 0:
        _update_vertices_range(
            _ZERO, n, body_q, body_v, body_invm, vert_body, vert_local, vert_point, point_q,
            point_v, point_invm, vert_pos, vert_vel, vert_invm,
        )  # fmt: skip
        return
    for job in prange(n_jobs):
        _update_vertices_range(
            job * n // n_jobs, (job + 1) * n // n_jobs, body_q, body_v, body_invm, vert_body,
            vert_local, vert_point, point_q, point_v, point_invm, vert_pos, vert_vel,
            vert_invm,
        )  # fmt: skip


@njit(cache=True)
def _update_nodes_range(
    n0, n1, node_va, node_vb, node_xi, vert_pos, vert_vel, vert_invm, node_pos, node_vel,
    node_invm,
):  # fmt: skip
    # a range counted from 0 after a test of n0's sign lets LLVM prove n >= 0 and drop the
    # negative-index wrap of every [n] (range(n0, n1) keeps it): the same code as a loop
    # over range(n) (5-7 % of the contact kernel's ranges; not timed on this one)
    if n0 < 0:
        return
    for k in range(n1 - n0):
        n = n0 + k
        a = node_va[n]
        b = node_vb[n]
        xi = node_xi[n]
        for d in range(2):
            node_pos[n, d] = (1.0 - xi) * vert_pos[a, d] + xi * vert_pos[b, d]
            node_vel[n, d] = (1.0 - xi) * vert_vel[a, d] + xi * vert_vel[b, d]
        node_invm[n] = (1.0 - xi) * vert_invm[a] + xi * vert_invm[b]


@njit(cache=True, parallel=PRANGE_ONLY)
def update_nodes(
    node_va, node_vb, node_xi, vert_pos, vert_vel, vert_invm, node_pos, node_vel, node_invm,
    n_jobs,
):  # fmt: skip
    """Nodes interpolate the vertices of their own segment (exact for rigid owners); in
    ``n_jobs`` ranges on numba's threads as :func:`update_vertices`."""
    n = node_va.shape[0]
    if n_jobs == 0:
        _update_nodes_range(
            _ZERO, n, node_va, node_vb, node_xi, vert_pos, vert_vel, vert_invm, node_pos,
            node_vel, node_invm,
        )  # fmt: skip
        return
    for job in prange(n_jobs):
        _update_nodes_range(
            job * n // n_jobs, (job + 1) * n // n_jobs, node_va, node_vb, node_xi, vert_pos,
            vert_vel, vert_invm, node_pos, node_vel, node_invm,
        )  # fmt: skip


@njit(cache=True)
def _add_vertex_force(v, fx, fy, body_q, vert_body, vert_point, vert_pos, body_f, point_f):
    p = vert_point[v]
    if p >= 0:
        point_f[p, 0] += fx
        point_f[p, 1] += fy
        return
    b = vert_body[v]
    body_f[b, 0] += fx
    body_f[b, 1] += fy
    body_f[b, 2] += (vert_pos[v, 0] - body_q[b, 0]) * fy - (vert_pos[v, 1] - body_q[b, 1]) * fx


@njit(cache=True)
def gather_vertex_forces(body_q, vert_body, vert_point, vert_pos, force, col, body_f, point_f):
    """Add vertex forces ``force[:, col:col+2]`` to their owners (rigid bodies with the
    moment about the body's reference point, or deformable points)."""
    for v in range(vert_body.shape[0]):
        _add_vertex_force(
            v, force[v, col], force[v, col + 1], body_q, vert_body, vert_point, vert_pos,
            body_f, point_f,
        )  # fmt: skip


@njit(cache=True)
def gather_contact_forces(body_q, vert_body, vert_point, vert_pos, vert_f, body_fcat, point_fcat):
    """Vertex forces (elastic columns 0-1, damping 2-3) to the contact categories of their
    owners, in one pass."""
    _gather_contact_range(
        _ZERO, vert_body.shape[0], body_q, vert_body, vert_point, vert_pos, vert_f, body_fcat,
        point_fcat,
    )  # fmt: skip


@njit(cache=True)
def owner_cuts(owner, n_jobs):
    """``n_jobs + 1`` indices cutting ``0:len(owner)`` into ranges of about equal size that
    never split a run of equal owners (``owner`` sorted: nodes and vertices are numbered
    body after body), so that ranges of nodes or vertices write disjoint vertices, bodies
    and points, each in the serial order."""
    n = owner.shape[0]
    cuts = np.empty(n_jobs + 1, np.int64)
    cuts[0] = 0
    for job in range(1, n_jobs):
        i = max(job * n // n_jobs, cuts[job - 1])
        while 0 < i < n and owner[i] == owner[i - 1]:
            i += 1
        cuts[job] = i
    cuts[n_jobs] = n
    return cuts


@njit(cache=True, parallel=PRANGE_ONLY)
def scatter_and_gather(
    node_va, node_vb, node_xi, node_f, vert_f, body_q, vert_body, vert_point, vert_pos,
    body_fcat, point_fcat, node_cuts, vert_cuts,
):  # fmt: skip
    """:func:`scatter_node_forces` then :func:`gather_contact_forces` on numba's threads,
    one range of :func:`owner_cuts` each (the serial bits)."""
    for job in prange(node_cuts.shape[0] - 1):
        scatter_node_range(
            node_cuts[job], node_cuts[job + 1], node_va, node_vb, node_xi, node_f, vert_f
        )
    for job in prange(vert_cuts.shape[0] - 1):
        _gather_contact_range(
            vert_cuts[job], vert_cuts[job + 1], body_q, vert_body, vert_point, vert_pos,
            vert_f, body_fcat, point_fcat,
        )  # fmt: skip


@njit(cache=True)
def _gather_contact_range(
    v0, v1, body_q, vert_body, vert_point, vert_pos, vert_f, body_fcat, point_fcat
):  # fmt: skip
    if v0 < 0:  # (see _update_nodes_range)
        return
    for k in range(v1 - v0):
        v = v0 + k
        p = vert_point[v]
        if p >= 0:
            for cat in range(2):
                point_fcat[p, CAT_CONTACT + cat, 0] += vert_f[v, 2 * cat]
                point_fcat[p, CAT_CONTACT + cat, 1] += vert_f[v, 2 * cat + 1]
            continue
        b = vert_body[v]
        rx = vert_pos[v, 0] - body_q[b, 0]
        ry = vert_pos[v, 1] - body_q[b, 1]
        for cat in range(2):
            fx = vert_f[v, 2 * cat]
            fy = vert_f[v, 2 * cat + 1]
            body_fcat[b, CAT_CONTACT + cat, 0] += fx
            body_fcat[b, CAT_CONTACT + cat, 1] += fy
            body_fcat[b, CAT_CONTACT + cat, 2] += rx * fy - ry * fx


@njit(cache=True)
def pressure_forces(
    press_seg, press_p, seg_a, seg_b, seg_next, seg_prev, body_q, vert_body, vert_point,
    vert_pos, body_f, point_f,
):  # fmt: skip
    r"""Follower pressure p on segments: force -p L n w at mid-segment, half to each vertex.

    ``n`` is the right-hand (outward, contact-side) normal, so p > 0 pushes on the outward
    face of a grain skin; a membrane loaded on its outer (left) face carries p = -σ3.
    ``w = 1`` on rigid skins.  On a membrane segment (one end a deformable point)

    .. math:: w = \mathrm{clip}\left(1 + \frac{\hat e \cdot \hat c}{c_0}, 0, 1\right),
        \qquad c_0 = 0.1,

    with ``e`` the segment and ``c`` the chord of the three segments centred on it (from
    the start of the previous to the end of the next).  A segment turned back against its
    neighbours (the middle of a Z-fold, ``e . c < 0``) would be pushed outwards through the
    layer that covers it (the strips have no self-contact), with nothing to hold it; it
    gets no load, so that the fold is pressed onto the grains by its forward segments only
    (σ3 over their length: the fold's load is overestimated by σ3 times the turned-back
    length, as if the confining fluid did not enter the fold).  The weight ramps over
    cos = 0 .. -c0 (90 to 96 degrees) so that the force stays continuous; a segment not
    turned back keeps the full pressure.  The pressure work is integrated from these
    forces, so the energy balance holds whatever w is.
    """
    for k in range(press_seg.shape[0]):
        a, b, fx, fy = pressure_force(k, press_seg, press_p, seg_a, seg_b, seg_next, seg_prev,
                                      vert_point, vert_pos)  # fmt: skip
        _add_vertex_force(a, fx, fy, body_q, vert_body, vert_point, vert_pos, body_f, point_f)
        _add_vertex_force(b, fx, fy, body_q, vert_body, vert_point, vert_pos, body_f, point_f)


@njit(cache=True, inline="always")
def pressure_force(k, press_seg, press_p, seg_a, seg_b, seg_next, seg_prev, vert_point,
                   vert_pos):  # fmt: skip
    """Pressure entry ``k`` of :func:`pressure_forces`: its segment's vertices ``a``, ``b``
    and the force each receives (the same one), shared with the CUDA kernel."""
    s = press_seg[k]
    a = seg_a[s]
    b = seg_b[s]
    ex = vert_pos[b, 0] - vert_pos[a, 0]
    ey = vert_pos[b, 1] - vert_pos[a, 1]
    w = 1.0
    if vert_point[a] >= 0 or vert_point[b] >= 0:
        ca = seg_a[seg_prev[s]] if seg_prev[s] >= 0 else a
        cb = seg_b[seg_next[s]] if seg_next[s] >= 0 else b
        cx = vert_pos[cb, 0] - vert_pos[ca, 0]
        cy = vert_pos[cb, 1] - vert_pos[ca, 1]
        norm = math.sqrt((ex * ex + ey * ey) * (cx * cx + cy * cy))
        if norm > 0.0:
            w = min(1.0, max(0.0, 1.0 + (ex * cx + ey * cy) / (norm * PRESSURE_RAMP)))
    # right-hand normal times length is (ey, -ex)
    return a, b, -0.5 * w * press_p[k] * ey, 0.5 * w * press_p[k] * ex


# numpy's error model, as on the CUDA target: a strip squeezed to zero length gives NaN
# forces and energy, which the drivers' next record reports as a blown-up run, rather than
# a ZeroDivisionError out of the time loop
@njit(cache=True, error_model="numpy")
def strip_forces(
    spring_a, spring_b, spring_l0, spring_ea, body_q, vert_body, vert_point, vert_pos, body_f,
    point_f,
):  # fmt: skip
    r"""Axial springs of the membrane strips; returns their strain energy [J/m].

    .. math:: T = E h (\ell - \ell_0) / \ell_0, \qquad E = E h (\ell - \ell_0)^2 / (2 \ell_0)
    """
    energy = 0.0
    for k in range(spring_a.shape[0]):
        a, b, fx, fy, e = strip_force(k, spring_a, spring_b, spring_l0, spring_ea, vert_pos)
        energy += e
        _add_vertex_force(a, fx, fy, body_q, vert_body, vert_point, vert_pos, body_f, point_f)
        _add_vertex_force(b, -fx, -fy, body_q, vert_body, vert_point, vert_pos, body_f, point_f)
    return energy


@njit(cache=True, inline="always")
def strip_force(k, spring_a, spring_b, spring_l0, spring_ea, vert_pos):
    """Strip spring ``k`` of :func:`strip_forces`: its vertices, the force on ``a`` (``b``
    receives the opposite) and its strain energy, shared with the CUDA kernel."""
    a = spring_a[k]
    b = spring_b[k]
    ex = vert_pos[b, 0] - vert_pos[a, 0]
    ey = vert_pos[b, 1] - vert_pos[a, 1]
    length = math.sqrt(ex * ex + ey * ey)
    stretch = length - spring_l0[k]
    tension = spring_ea[k] * stretch / spring_l0[k]
    return a, b, tension * ex / length, tension * ey / length, 0.5 * tension * stretch


@njit(cache=True, parallel=PRANGE_ONLY)
def _zero(a, n_jobs):
    """a[...] = 0 for an array of shape (n, N_CAT, d), in ``n_jobs`` ranges of rows on
    numba's threads (0: serial)."""
    n = a.shape[0]
    if n_jobs == 0:
        a[:, :, :] = 0.0
        return
    for job in prange(n_jobs):
        a[job * n // n_jobs : (job + 1) * n // n_jobs, :, :] = 0.0


@njit(cache=True)
def compute_forces(
    bodies, body_fcat, points, point_fcat, geometry, strips, contacts, loads, buffers,
    elements, absorbing, threads, energy,
):  # fmt: skip
    """Positions of vertices and nodes from their owners, then all forces by category
    (``energy``: also the contacts' stored energies, see :func:`contact_forces`;
    ``parallel``: the number of numba's threads to run the contacts on, 0 for the serial
    kernel; :func:`contact_forces_planned` with its scratch ``c_rec`` on the contacts'
    :func:`~labquake.solver.contact._kernels_parallel.chunk_plan` ``chunk_start``,
    ``chunk_straddle``, ``scratch_start``, ``scratch``, then :func:`scatter_and_gather` on
    the ranges ``node_cuts`` and ``vert_cuts`` of :func:`owner_cuts`: the same bits)."""
    body_q, body_v, body_invm = bodies.q, bodies.v, bodies.invm
    point_q, point_v, point_invm = points.q, points.v, points.invm
    g = geometry
    vert_body, vert_local, vert_point = g.vert_body, g.vert_local, g.vert_point
    vert_pos, vert_vel, vert_invm = g.vert_pos, g.vert_vel, g.vert_invm
    node_va, node_vb, node_xi = g.node_va, g.node_vb, g.node_xi
    node_pos, node_vel, node_invm, node_w = g.node_pos, g.node_vel, g.node_invm, g.node_w
    seg_a, seg_b, seg_next, seg_prev = g.seg_a, g.seg_b, g.seg_next, g.seg_prev
    seg_corner = g.seg_corner
    spring_a, spring_b, spring_l0, spring_ea = strips.a, strips.b, strips.l0, strips.ea
    c = contacts
    c_node, c_body, c_seg, c_t, c_dn, c_dt = c.node, c.body, c.seg, c.t, c.dn, c.dt
    c_pn, c_pt, c_damage, c_dmax, c_slip = c.pn, c.pt, c.damage, c.dmax, c.slip
    c_lost, c_law, c_w, c_shift = c.lost, c.law, c.w, c.shift
    n_contacts, law, c_damp = c.n, c.laws, c.damp
    press_seg, press_p, global_damping = loads.press_seg, loads.press_p, loads.global_damping
    node_f, vert_f, acc = buffers.node_f, buffers.vert_f, buffers.acc
    e = elements
    tri, tri_dndx, tri_area, tri_lam, tri_mu = e.tri, e.dndx, e.area, e.lam, e.mu
    tri_beta, corotational = e.beta, e.corotational
    point_alpha, point_dashpot = absorbing.alpha, absorbing.dashpot
    point_vref, point_vref_src = absorbing.vref, absorbing.vref_src
    c_rec, parallel = threads.rec, threads.parallel
    node_cuts, vert_cuts = threads.node_cuts, threads.vert_cuts
    chunk_start, chunk_straddle = threads.chunk_start, threads.chunk_straddle
    scratch_start, scratch = threads.scratch_start, threads.scratch
    update_vertices(
        body_q, body_v, body_invm, vert_body, vert_local, vert_point, point_q, point_v,
        point_invm, vert_pos, vert_vel, vert_invm, parallel,
    )  # fmt: skip
    update_nodes(
        node_va, node_vb, node_xi, vert_pos, vert_vel, vert_invm, node_pos, node_vel, node_invm,
        parallel,
    )  # fmt: skip
    if parallel:
        stuck = contact_forces_planned(
            node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a,
            seg_b, seg_next, seg_prev, seg_corner, c_node, c_body, c_seg, c_t, c_dn, c_dt,
            c_pn, c_pt, c_damage, c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts,
            law, c_damp, node_f, vert_f, acc, c_rec, chunk_start, chunk_straddle, scratch_start,
            scratch, parallel, energy,
        )  # fmt: skip
    else:
        stuck = contact_forces(
            node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel, vert_invm, seg_a,
            seg_b, seg_next, seg_prev, seg_corner, c_node, c_body, c_seg, c_t, c_dn, c_dt,
            c_pn, c_pt, c_damage, c_dmax, c_slip, c_lost, c_law, c_w, c_shift, n_contacts,
            law, c_damp, node_f, vert_f, acc, energy,
        )  # fmt: skip
    _zero(body_fcat, parallel)
    _zero(point_fcat, parallel)
    if parallel:
        scatter_and_gather(
            node_va, node_vb, node_xi, node_f, vert_f, body_q, vert_body, vert_point,
            vert_pos, body_fcat, point_fcat, node_cuts, vert_cuts,
        )  # fmt: skip
    else:
        scatter_node_forces(node_va, node_vb, node_xi, node_f, vert_f)
        gather_contact_forces(
            body_q, vert_body, vert_point, vert_pos, vert_f, body_fcat, point_fcat
        )  # fmt: skip
    pressure_forces(
        press_seg, press_p, seg_a, seg_b, seg_next, seg_prev, body_q, vert_body, vert_point,
        vert_pos,
        body_fcat[:, CAT_EXTERNAL, :], point_fcat[:, CAT_EXTERNAL, :],
    )  # fmt: skip
    acc[ACC_STRIP] = strip_forces(
        spring_a, spring_b, spring_l0, spring_ea, body_q, vert_body, vert_point, vert_pos,
        body_fcat[:, CAT_STRIP, :], point_fcat[:, CAT_STRIP, :],
    )  # fmt: skip
    if tri.shape[0] > 0:
        acc[ACC_FEM] = fem_forces(
            tri, tri_dndx, tri_area, tri_lam, tri_mu, tri_beta, corotational, point_q, point_v,
            point_fcat[:, CAT_FEM, :], point_fcat[:, CAT_VISCOUS, :],
        )  # fmt: skip
        absorbing_forces(
            point_alpha, point_dashpot, point_v, point_vref, point_vref_src, point_invm,
            point_fcat[:, CAT_ABSORB, :],
        )  # fmt: skip
    if global_damping > 0.0:
        for b in range(body_q.shape[0]):
            for d in range(3):
                if body_invm[b, d] > 0.0:
                    body_fcat[b, CAT_GLOBAL, d] = -global_damping * body_v[b, d] / body_invm[b, d]
        for p in range(point_q.shape[0]):
            if point_invm[p] > 0.0:
                for d in range(2):
                    point_fcat[p, CAT_GLOBAL, d] = -global_damping * point_v[p, d] / point_invm[p]
    return stuck


@njit(cache=True, error_model="numpy")
def corner_bounds(vert_pos, vert_point, seg_a, seg_b, seg_next, seg_prev):
    """tan(φ/2) of the turn φ at each segment's start (column 0) and end corner (column 1),
    for the segment walk's guard (``contact._kernels._walk``): at a convex corner the
    turn with a margin (relative 1e-9 and 1e-12 rad of round-off where both segments are
    rigid; 0.05 rad where one has a deformable vertex, whose corner turns as it strains
    between rebuilds), inf at a reflex or nearly reversed corner (no exclusion), 0 at an
    open end (no neighbour to switch to).  One pass over the segments at a rebuild; a
    segment of zero length has no direction (0/0 is NaN here, not an error) and gets inf
    at both ends, as with the numpy version this replaced."""
    n = seg_a.shape[0]
    out = np.zeros((n, 2))
    update_corner_bounds(vert_pos, vert_point, seg_a, seg_b, seg_next, seg_prev,
                         np.arange(n), out)  # fmt: skip
    return out


@njit(cache=True, error_model="numpy")
def update_corner_bounds(vert_pos, vert_point, seg_a, seg_b, seg_next, seg_prev, rows, out):
    """:func:`corner_bounds` of the segments ``rows`` only, written to their rows of
    ``out`` (a rebuild renews the deformable ones: a rigid polygon's turns do not change
    as it moves, up to round-off far inside the bound's margin)."""
    for r in range(rows.shape[0]):
        s = rows[r]
        out[s, 0] = 0.0
        out[s, 1] = 0.0
        ex = vert_pos[seg_b[s], 0] - vert_pos[seg_a[s], 0]
        ey = vert_pos[seg_b[s], 1] - vert_pos[seg_a[s], 1]
        norm = math.sqrt(ex * ex + ey * ey)
        tx = ex / norm
        ty = ey / norm
        soft = vert_point[seg_a[s]] >= 0 or vert_point[seg_b[s]] >= 0
        for col in range(2):
            nb = seg_next[s] if col == 1 else seg_prev[s]
            if nb < 0:
                continue
            fx = vert_pos[seg_b[nb], 0] - vert_pos[seg_a[nb], 0]
            fy = vert_pos[seg_b[nb], 1] - vert_pos[seg_a[nb], 1]
            fn = math.sqrt(fx * fx + fy * fy)
            ux = fx / fn
            uy = fy / fn
            # the turn from the earlier segment to the later one along the contour
            if col == 1:
                phi = math.atan2(tx * uy - ty * ux, tx * ux + ty * uy)
            else:
                phi = math.atan2(ux * ty - uy * tx, ux * tx + uy * ty)
            if soft or vert_point[seg_a[nb]] >= 0 or vert_point[seg_b[nb]] >= 0:
                phi_eff = phi + 0.05
            else:
                phi_eff = phi * (1 + 1e-9) + 1e-12
            if phi > 0.0 and phi_eff < math.pi - 1e-6:
                out[s, col] = math.tan(0.5 * phi_eff)
            else:
                out[s, col] = np.inf


@njit(cache=True)
def kinetic_energy(body_v, body_invm, point_v, point_invm):
    e = 0.0
    for b in range(body_v.shape[0]):
        for d in range(3):
            if body_invm[b, d] > 0.0:
                e += 0.5 * body_v[b, d] ** 2 / body_invm[b, d]
    for p in range(point_v.shape[0]):
        if point_invm[p] > 0.0:
            e += 0.5 * (point_v[p, 0] ** 2 + point_v[p, 1] ** 2) / point_invm[p]
    return e


@njit(cache=True)
def max_displacement(body_q, body_q_ref, body_radius, point_q, point_q_ref):
    """Largest displacement of any body point or deformable point since the reference [m]:
    a body's translation plus |rotation| times its radius, a point's translation."""
    m = _displacement_range(_ZERO, body_q.shape[0], body_q, body_q_ref, body_radius)
    no_radius = np.zeros(0)
    return larger_displacement(
        m, _displacement_range(_ZERO, point_q.shape[0], point_q, point_q_ref, no_radius)
    )


@njit(cache=True)
def _kick(fcat, invm_dof, vel, half):
    for i in range(vel.shape[0]):
        for d in range(vel.shape[1]):
            if invm_dof[i, d] > 0.0:
                f = 0.0
                for cat in range(N_CAT):
                    f += fcat[i, cat, d]
                vel[i, d] += half * f * invm_dof[i, d]


@njit(cache=True)
def _kick_total_range(r0, r1, f_total, invm_dof, vel, half):
    """:func:`_kick` with the total forces the step before kept (:func:`_work_and_kick`),
    rows ``r0:r1``: the same sums, read from 8 to 24 bytes per body instead of 64 to 192."""
    if r0 < 0:  # (counted from 0: LLVM knows i >= 0, see _update_nodes_range)
        return
    for k in range(r1 - r0):
        i = r0 + k
        for d in range(vel.shape[1]):
            if invm_dof[i, d] > 0.0:
                vel[i, d] += half * f_total[i, d] * invm_dof[i, d]


@njit(cache=True, parallel=PRANGE_ONLY)
def _kick_total(f_total, invm_dof, vel, half, n_jobs):
    """:func:`_kick_total_range` over all rows, in ``n_jobs`` ranges on numba's threads (0:
    serial; a pure map, the same bits either way)."""
    n = vel.shape[0]
    if n_jobs == 0:
        _kick_total_range(_ZERO, n, f_total, invm_dof, vel, half)
        return
    for job in prange(n_jobs):
        _kick_total_range(job * n // n_jobs, (job + 1) * n // n_jobs, f_total, invm_dof, vel,
                          half)  # fmt: skip


@njit(cache=True)
def rigid_groups(group_ptr, group_points, group_free, point_v, point_invm):
    """Points of a group move as one rigid translation in its free directions (a rigid
    plate made of a block's outer-face nodes): after a kick, their velocities are replaced
    by the mass-weighted mean (the velocity projection of the constraint, which conserves
    momentum; the constraint forces sum to zero and do no work on the common motion).

    ``group_ptr`` (n_groups + 1) and ``group_points`` are the groups in CSR form,
    ``group_free`` (n_groups, 2) the directions they are free in (a held direction moves
    at its prescribed velocity already).
    """
    for g in range(group_ptr.shape[0] - 1):
        for d in range(2):
            rigid_group(g, d, group_ptr, group_points, group_free, point_v, point_invm)


@njit(cache=True, inline="always")
def rigid_group(g, d, group_ptr, group_points, group_free, point_v, point_invm):
    """:func:`rigid_groups` of group ``g`` in direction ``d`` (the groups are disjoint, so
    each group and direction is independent of the others)."""
    if not group_free[g, d]:
        return
    mass = 0.0
    momentum = 0.0
    for k in range(group_ptr[g], group_ptr[g + 1]):
        p = group_points[k]
        m = 1.0 / point_invm[p]
        mass += m
        momentum += m * point_v[p, d]
    v = momentum / mass
    for k in range(group_ptr[g], group_ptr[g + 1]):
        point_v[group_points[k], d] = v


@njit(cache=True)
def _drift_range(r0, r1, q, v, dt):
    if r0 < 0:
        return
    for k in range(r1 - r0):
        i = r0 + k
        for d in range(q.shape[1]):
            q[i, d] += dt * v[i, d]


@njit(cache=True, parallel=PRANGE_ONLY)
def _drift(q, v, dt, n_jobs):
    """q += dt v, in ``n_jobs`` ranges on numba's threads as :func:`_kick_total`."""
    n = q.shape[0]
    if n_jobs == 0:
        _drift_range(_ZERO, n, q, v, dt)
        return
    for job in prange(n_jobs):
        _drift_range(job * n // n_jobs, (job + 1) * n // n_jobs, q, v, dt)


@njit(cache=True)
def _displacement_range(r0, r1, q, q_ref, radius):
    """Largest displacement of rows ``r0:r1`` since the reference: for rigid bodies
    (``radius`` given, one per row) the translation plus |rotation| times the radius, for
    points the translation."""
    m = 0.0
    if r0 < 0:
        return m
    for k in range(r1 - r0):
        i = r0 + k
        d = math.hypot(q[i, 0] - q_ref[i, 0], q[i, 1] - q_ref[i, 1])
        if radius.shape[0] > 0:
            d += abs(q[i, 2] - q_ref[i, 2]) * radius[i]
        if not d <= m:  # (max(m, d) would keep m against a NaN)
            if d != d:
                return d  # a position that is not finite: the caller stops on it
            m = d
    return m


@njit(cache=True, inline="always")
def larger_displacement(a, b):
    """The larger of two displacements, NaN if either is (numpy's ``max``; the builtin
    keeps its first argument against a NaN)."""
    return a if (a != a or a >= b) else b


@njit(cache=True, parallel=PRANGE_ONLY)
def _max_displacement_threaded(body_q, body_q_ref, body_radius, point_q, point_q_ref, n_jobs):
    """:func:`max_displacement` in ``n_jobs`` ranges of bodies and of points on numba's
    threads (a maximum: the same value in any order)."""
    out = np.zeros(2 * n_jobs)
    nb = body_q.shape[0]
    npt = point_q.shape[0]
    no_radius = np.zeros(0)
    for job in prange(2 * n_jobs):
        if job < n_jobs:
            out[job] = _displacement_range(job * nb // n_jobs, (job + 1) * nb // n_jobs,
                                           body_q, body_q_ref, body_radius)  # fmt: skip
        else:
            k = job - n_jobs
            out[job] = _displacement_range(k * npt // n_jobs, (k + 1) * npt // n_jobs,
                                           point_q, point_q_ref, no_radius)  # fmt: skip
    m = 0.0
    for job in range(2 * n_jobs):
        m = larger_displacement(m, out[job])
    return m


# work accumulator of each force category (-1: the external one, booked apart)
_CAT_WORK = (W_CONTACT_BODY, W_DAMPING, -1, W_GLOBAL_DAMPING, W_STRIP_BODY, W_FEM_BODY,
             W_VISCOUS, W_ABSORB)  # fmt: skip


# rows (bodies or points) per block of the step's work: each block sums its rows' terms, then
# the blocks are added by groups (group_sums), so that the bits do not depend on the number
# of threads (numba's, or a CUDA device's: one thread per block of 64 rows there)
WORK_BLOCK = 64


@njit(cache=True)
def _work_and_kick_range(r0, r1, fcat, fcat_old, invm_dof, vel, dt, work, half, f_total):
    """Rows ``r0:r1`` of :func:`_work_and_kick`, their work added to ``work``."""
    if r0 < 0:
        return
    for k in range(r1 - r0):
        i = r0 + k
        for d in range(vel.shape[1]):
            dq = 0.5 * dt * vel[i, d]
            prescribed = invm_dof[i, d] == 0.0
            driver = 0.0
            f = 0.0
            for cat in range(N_CAT):
                f += fcat[i, cat, d]
                w = (fcat[i, cat, d] + fcat_old[i, cat, d]) * dq
                if cat == CAT_EXTERNAL:
                    # a pressure on a prescribed direction does no work on the system
                    if not prescribed:
                        work[W_PRESSURE] += w
                    continue
                work[_CAT_WORK[cat]] -= w
                if cat != CAT_GLOBAL and cat != CAT_ABSORB:
                    driver += w
            if prescribed:
                # prescribed motion: the driver does the work against the sample's forces
                work[W_BOUNDARY] -= driver
            if invm_dof[i, d] > 0.0:
                f_total[i, d] = f
                vel[i, d] += half * f * invm_dof[i, d]


@njit(cache=True, parallel=PRANGE_ONLY)
def _work_and_kick(fcat, fcat_old, invm_dof, vel, dt, work, half, f_total, n_jobs):
    """Work of each force category over the step (trapezoid on forces, exact drift), then
    the second half kick of each free direction in the same pass over the forces, keeping
    its total force in ``f_total`` for the next step's first kick (:func:`_kick_total`).
    A direction's work uses its velocity before its kick, as if work and kick were two
    passes.  The rows go in blocks of ``WORK_BLOCK``, on numba's threads when ``n_jobs``
    > 0, each block's work summed apart and the blocks' sums added to ``work`` by groups
    (:func:`~labquake.solver.contact._kernels.group_sums`): the same bits for any thread
    count (one running sum over all rows would differ at round-off)."""
    n = vel.shape[0]
    n_blocks = (n + WORK_BLOCK - 1) // WORK_BLOCK
    part = np.zeros((n_blocks, work.shape[0]))
    if n_jobs == 0:
        for blk in range(n_blocks):
            _work_and_kick_range(blk * WORK_BLOCK, min(n, (blk + 1) * WORK_BLOCK), fcat,
                                 fcat_old, invm_dof, vel, dt, part[blk], half, f_total)  # fmt: skip
    else:
        for blk in prange(n_blocks):
            _work_and_kick_range(blk * WORK_BLOCK, min(n, (blk + 1) * WORK_BLOCK), fcat,
                                 fcat_old, invm_dof, vel, dt, part[blk], half, f_total)  # fmt: skip
    for k in range(work.shape[0]):
        work[k] = group_sums(part[:, k], n_blocks, work[k])


@njit(cache=True)
def _absorb_reference_work(fcat, fcat_old, point_vref, point_vref_src, point_v, dt):
    """Work of the absorbing forces along the reference motion over the step,
    sum of f . v_ref dt (trapezoid on the forces): the part of their work that the
    driving plate does, not dissipation (the dissipation is -f . (v - v_ref) >= 0).
    Summed by blocks of ``WORK_BLOCK`` points, the blocks by groups of ``SUM_GROUP`` (a
    device sums its blocks and groups in parallel, with the same bits)."""
    n = point_v.shape[0]
    n_blocks = (n + WORK_BLOCK - 1) // WORK_BLOCK
    total = 0.0
    for g0 in range(0, n_blocks, SUM_GROUP):  # (group_sums' order, without an array)
        w = 0.0
        for blk in range(g0, min(g0 + SUM_GROUP, n_blocks)):
            w += absorb_reference_range(blk * WORK_BLOCK, min(n, (blk + 1) * WORK_BLOCK),
                                        fcat, fcat_old, point_vref, point_vref_src, point_v,
                                        dt)  # fmt: skip
        total += w
    return total


@njit(cache=True)
def absorb_reference_range(p0, p1, fcat, fcat_old, point_vref, point_vref_src, point_v, dt):
    """:func:`_absorb_reference_work` of the points ``p0:p1``, in order."""
    w = 0.0
    for p in range(p0, p1):
        fx = 0.5 * (fcat[p, CAT_ABSORB, 0] + fcat_old[p, CAT_ABSORB, 0])
        fy = 0.5 * (fcat[p, CAT_ABSORB, 1] + fcat_old[p, CAT_ABSORB, 1])
        if fx == 0.0 and fy == 0.0:
            continue
        src = point_vref_src[p]
        if src >= 0:
            w += (fx * point_v[src, 0] + fy * point_v[src, 1]) * dt
        else:
            w += (fx * point_vref[p, 0] + fy * point_vref[p, 1]) * dt
    return w


# servo parameters (``servo_params``): update interval [steps], target force [N/m],
# stiffness x response time [N s/m^2 per m] (the force error over it is the velocity), cap
SERVO_EVERY = 0
SERVO_TARGET = 1
SERVO_STIFFNESS_TIME = 2
SERVO_CAP = 3


@njit(cache=True)
def servo_update(point_fcat, point_v, point_invm, servo_points, servo_params, work):
    """Set the y velocity of the (held) ``servo_points`` from the error of the y force
    they receive from the body (elastic, viscous, absorbing and contact forces) against
    the target: :math:`v = -(F^* - F) / (k \tau)`, capped (a servo-controlled press).  The
    kinetic energy the change adds counts as boundary work, as for any set velocity."""
    f = 0.0
    for k in range(servo_points.shape[0]):
        a, b = servo_point_force(point_fcat, servo_points[k])
        f += a
        f += b
    v = servo_velocity(f, servo_params)
    for k in range(servo_points.shape[0]):
        p = servo_points[k]
        work[W_BOUNDARY] += servo_work(point_invm, point_v, p, v)
        point_v[p, 1] = v


@njit(cache=True, inline="always")
def servo_point_force(point_fcat, p):
    """Servo point ``p``'s y force from the body, in two partial sums (elastic and
    viscous, absorbing and contact: :func:`servo_update` adds them in this order; shared
    with the CUDA kernel)."""
    return (point_fcat[p, CAT_FEM, 1] + point_fcat[p, CAT_VISCOUS, 1],
            point_fcat[p, CAT_ABSORB, 1] + point_fcat[p, CAT_CONTACT, 1])  # fmt: skip


@njit(cache=True, inline="always")
def servo_velocity(f, servo_params):
    """The servo's velocity for the y force ``f`` on its points (:func:`servo_update`)."""
    v = -(servo_params[SERVO_TARGET] - f) / servo_params[SERVO_STIFFNESS_TIME]
    cap = servo_params[SERVO_CAP]
    return min(max(v, -cap), cap)


@njit(cache=True, inline="always")
def servo_work(point_invm, point_v, p, v):
    """The boundary work of setting point ``p``'s y velocity to ``v``: its kinetic
    energy's change (:func:`servo_update`)."""
    m = 1.0 / point_invm[p]
    return 0.5 * m * (v * v - point_v[p, 1] * point_v[p, 1])


@njit(cache=True)
def run_steps(
    n_steps, dt, rebuild_distance, bodies, body_fcat, body_fcat_old, points, point_fcat,
    point_fcat_old, geometry, strips, contacts, loads, buffers, elements, absorbing, threads,
    groups, split_damp, work, energy_out, step0, time0, servo, stations,
):  # fmt: skip
    """Advance up to ``n_steps`` velocity-Verlet steps.

    Inside the loop, on the run's global step count (``step0`` steps done before this
    call, at time ``time0``), so that a run cut into other calls does the same:

    * a servo (``servo_points`` non-empty) updates the held y velocity of those points
      every ``servo_params[SERVO_EVERY]`` steps (:func:`servo_update`);
    * split damping (``split_damp`` the kernel's ``c_damp``; None for explicit damping)
      integrates the contact dashpots after each step (:func:`damp_contacts`).  None
      prunes that branch before numba types it: a run of the default explicit scheme does
      not compile the split pass (a quarter of a first run's compilation), and a split run
      compiles its own loop;
    * fault stations (``sample_every`` > 0; the ``st_*`` arrays of
      :class:`~labquake.solver.output.stations.FaultStations`) are sampled every
      ``sample_every`` steps into row ``buf_count[0]`` of the ``buf_*`` buffers (their
      time, the monitored angle and Eq. 6's friction in ``buf_time``, ``buf_theta``,
      ``buf_mu``); the loop returns after the sample that fills them, for the caller to
      empty them.

    Kinematic directions (inverse mass 0) move at their prescribed velocity.  ``point_invm2``
    is ``point_invm`` repeated over (x, y), shape (n_points, 2).  ``body_fcat`` and
    ``point_fcat`` must hold the forces of the current state on entry (and hold those of
    the final state on return).  Stops early, after a completed step, when a body or point
    has moved more than ``rebuild_distance`` since the reference configuration (the caller
    rebuilds the contact list).  The contacts' stored energies (in ``acc``) are evaluated
    on the last step and on the recorded ones only.  ``energy_out[k]`` receives (kinetic,
    elastic CZM, elastic frictional contacts, strip strain energy) after step k.

    Returns
    -------
    steps : int
        Steps done.
    stuck : int
        Segment walks that hit their limit (0 in sane runs).
    """
    body_q, body_v, body_invm = bodies.q, bodies.v, bodies.invm
    body_q_ref, body_radius = bodies.q_ref, bodies.radius
    point_q, point_v, point_invm, point_invm2 = points.q, points.v, points.invm, points.invm2
    point_q_ref = points.q_ref
    g = geometry
    vert_body, vert_point, vert_pos = g.vert_body, g.vert_point, g.vert_pos
    node_va, node_vb, node_xi, node_pos = g.node_va, g.node_vb, g.node_xi, g.node_pos
    seg_a, seg_b = g.seg_a, g.seg_b
    c = contacts
    c_node, c_body, c_seg, c_t, c_shift, n_contacts = c.node, c.body, c.seg, c.t, c.shift, c.n
    acc = buffers.acc
    tri, tri_dndx, tri_lam, tri_mu = elements.tri, elements.dndx, elements.lam, elements.mu
    corotational = elements.corotational
    point_vref, point_vref_src = absorbing.vref, absorbing.vref_src
    parallel = threads.parallel
    group_ptr, group_points, group_free = groups.ptr, groups.points, groups.free
    point_group, group_invm = groups.point_group, groups.group_invm
    node_body, body_rigid = groups.node_body, groups.body_rigid
    servo_points, servo_params = servo.points, servo.params
    st = stations
    sample_every, st_period = st.every, st.period
    buf_rate, buf_slip, buf_normal, buf_shear = st.rate, st.slip, st.normal, st.shear
    buf_time, buf_theta, buf_mu, buf_count = st.time, st.theta, st.mu, st.count
    stuck = 0
    half = 0.5 * dt
    servo_every = int(servo_params[SERVO_EVERY]) if servo_points.shape[0] > 0 else 0
    capacity = buf_time.shape[0]
    body_out, body_old_out = body_fcat, body_fcat_old  # the caller's arrays, as on entry
    point_out, point_old_out = point_fcat, point_fcat_old
    swapped = False
    done_steps = n_steps
    # total force of each free direction, kept by the second kick for the next first one
    body_ftot = np.empty(body_v.shape)
    point_ftot = np.empty(point_v.shape)
    for step in range(n_steps):
        if step == 0:
            _kick(body_fcat, body_invm, body_v, half)
            _kick(point_fcat, point_invm2, point_v, half)
        else:
            _kick_total(body_ftot, body_invm, body_v, half, parallel)
            _kick_total(point_ftot, point_invm2, point_v, half, parallel)
        rigid_groups(group_ptr, group_points, group_free, point_v, point_invm)
        # the forces become the old ones by swapping the buffers, not copying them:
        # compute_forces overwrites every entry of the new ones (72 to 192 bytes per body
        # and point saved twice a step, memory traffic that cost more than the kicks)
        body_fcat, body_fcat_old = body_fcat_old, body_fcat
        point_fcat, point_fcat_old = point_fcat_old, point_fcat
        swapped = not swapped
        _drift(body_q, body_v, dt, parallel)
        _drift(point_q, point_v, dt, parallel)
        want_energy = step == n_steps - 1 or step < energy_out.shape[0]
        stuck += compute_forces(
            bodies, body_fcat, points, point_fcat, geometry, strips, contacts, loads, buffers,
            elements, absorbing, threads, want_energy,
        )  # fmt: skip
        # (the reference work reads other points' velocities: before the kicks)
        work[W_ABSORB_REF] += _absorb_reference_work(
            point_fcat, point_fcat_old, point_vref, point_vref_src, point_v, dt
        )
        for law_row in range(N_LAWS):
            work[W_BOND + law_row] += acc[ACC_BOND + law_row]
        # the step's work and the second half kick in one pass over the forces
        _work_and_kick(body_fcat, body_fcat_old, body_invm, body_v, dt, work, half, body_ftot,
                       parallel)  # fmt: skip
        _work_and_kick(point_fcat, point_fcat_old, point_invm2, point_v, dt, work, half,
                       point_ftot, parallel)  # fmt: skip
        rigid_groups(group_ptr, group_points, group_free, point_v, point_invm)
        if split_damp is not None:
            # the contact dashpots, each integrated exactly over the step in turn (split
            # from the velocity-Verlet step at the new positions, see damp_contacts)
            damp_contacts(
                dt, split_damp, c_node, c_body, c_seg, c_t, c_shift, n_contacts, node_body,
                body_rigid, node_va, node_vb, node_xi, node_pos, seg_a, seg_b, vert_body,
                vert_point, vert_pos, body_q, body_v, body_invm, point_v, point_invm2,
                point_group, group_ptr, group_points, group_invm, work, parallel,
            )  # fmt: skip
        if step < energy_out.shape[0]:
            energy_out[step, 0] = kinetic_energy(body_v, body_invm, point_v, point_invm)
            energy_out[step, 1] = acc[ACC_ELASTIC]
            frictional = 0.0
            for law_row in range(1, N_LAWS):
                frictional += acc[ACC_ELASTIC + law_row]
            energy_out[step, 2] = frictional
            energy_out[step, 3] = acc[ACC_STRIP] + acc[ACC_FEM]
        done = step0 + step + 1
        if servo_every > 0 and done % servo_every == 0:
            servo_update(point_fcat, point_v, point_invm, servo_points, servo_params, work)
        if sample_every > 0 and done % sample_every == 0:
            k = buf_count[0]
            theta, mu = sample_stations(
                point_q, point_v, st.ref_q, st.origin, st.lower_a, st.lower_b, st.lower_xi,
                st.lower_chain, st.upper_chain, st.upper_j, st.adj_ptr, st.adj_tri, st.adj_w,
                st.weights, tri, tri_dndx, tri_lam, tri_mu, corotational, buf_rate[k],
                buf_slip[k], buf_normal[k], buf_shear[k], st_period,
            )  # fmt: skip
            buf_time[k] = time0 + (step + 1) * dt
            buf_theta[k] = theta
            buf_mu[k] = mu
            buf_count[0] = k + 1
            if k + 1 == capacity:
                done_steps = step + 1
                break
        if parallel:
            moved = _max_displacement_threaded(body_q, body_q_ref, body_radius, point_q,
                                               point_q_ref, parallel)  # fmt: skip
        else:
            moved = max_displacement(body_q, body_q_ref, body_radius, point_q, point_q_ref)
        if not moved <= rebuild_distance:  # (or NaN: the caller names it)
            done_steps = step + 1
            break
    if swapped:
        # the caller's arrays hold each other's forces: exchange their contents, so that
        # they hold the current and the previous forces again
        for out, other in ((body_out, body_old_out), (point_out, point_old_out)):
            tmp = other.copy()
            other[:, :, :] = out
            out[:, :, :] = tmp
    return done_steps, stuck


@njit(cache=True, inline="always")
def _side_entries(
    va, vb, wa, wb, lever_x, lever_y, body_q, vert_body, vert_point, vert_pos, sign, n_ent,
    ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
):  # fmt: skip
    """Append the degrees of freedom of one side of a spring (two weighted vertices).

    Two vertices of one rigid body merge into one body entry whose lever arm is the point
    where the force acts (``lever``); otherwise each vertex is its own entry (a point, or
    a rigid body with the vertex as lever arm).
    """
    same_rigid = vert_point[va] < 0 and vert_point[vb] < 0 and vert_body[va] == vert_body[vb]
    if same_rigid:
        b = vert_body[va]
        ent_kind[n_ent] = 0
        ent_idx[n_ent] = b
        ent_w[n_ent] = sign * (wa + wb)
        ent_rx[n_ent] = lever_x - body_q[b, 0]
        ent_ry[n_ent] = lever_y - body_q[b, 1]
        return n_ent + 1
    for v, wv in ((va, wa), (vb, wb)):
        if vert_point[v] >= 0:
            ent_kind[n_ent] = 1
            ent_idx[n_ent] = vert_point[v]
            ent_rx[n_ent] = 0.0
            ent_ry[n_ent] = 0.0
        else:
            b = vert_body[v]
            ent_kind[n_ent] = 0
            ent_idx[n_ent] = b
            ent_rx[n_ent] = vert_pos[v, 0] - body_q[b, 0]
            ent_ry[n_ent] = vert_pos[v, 1] - body_q[b, 1]
        ent_w[n_ent] = sign * wv
        n_ent += 1
    return n_ent


@njit(cache=True, inline="always")
def _gershgorin_vectors(direction, n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, sq_body,
                        sq_point, g):  # fmt: skip
    """The mass-scaled kinematic vector g of a spring along x (``direction`` 0) or y (1)
    over its entries' degrees of freedom, into ``g`` (n_ent, 3); returns its 1-norm (for
    the Gershgorin rows; the eigenvalue operator uses g alone)."""
    ux = 1.0 if direction == 0 else 0.0
    uy = 1.0 - ux
    norm1 = 0.0
    for e in range(n_ent):
        i = ent_idx[e]
        if ent_kind[e] == 0:
            g[e, 0] = ent_w[e] * ux * sq_body[i, 0]
            g[e, 1] = ent_w[e] * uy * sq_body[i, 1]
            g[e, 2] = ent_w[e] * (ent_rx[e] * uy - ent_ry[e] * ux) * sq_body[i, 2]
        else:
            g[e, 0] = ent_w[e] * ux * sq_point[i]
            g[e, 1] = ent_w[e] * uy * sq_point[i]
            g[e, 2] = 0.0
        norm1 += abs(g[e, 0]) + abs(g[e, 1]) + abs(g[e, 2])
    return norm1


@njit(cache=True, inline="always")
def _gershgorin_add(
    n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, kw, sq_body, sq_point, row_body,
    row_point, g,
):  # fmt: skip
    """Row sums of one spring k g g^T (mass-scaled) for two orthogonal directions."""
    for direction in range(2):
        norm1 = _gershgorin_vectors(direction, n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
                                    sq_body, sq_point, g)  # fmt: skip
        for e in range(n_ent):
            i = ent_idx[e]
            if ent_kind[e] == 0:
                for d in range(3):
                    row_body[i, d] += kw * abs(g[e, d]) * norm1
            else:
                for d in range(2):
                    row_point[i, d] += kw * abs(g[e, d]) * norm1


@njit(cache=True, inline="always")
def _gershgorin_add_both(
    n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, kw, c, sq_body, sq_point, row_body,
    row_point, rowc_body, rowc_point, g,
):  # fmt: skip
    """:func:`_gershgorin_add` of a spring ``kw`` and a dashpot ``c`` (> 0) on the same
    degrees of freedom at once: their kinematic vectors are the same, so they are built
    once (each row gets the same sums, in the same order, as from two calls)."""
    for direction in range(2):
        norm1 = _gershgorin_vectors(direction, n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
                                    sq_body, sq_point, g)  # fmt: skip
        for e in range(n_ent):
            i = ent_idx[e]
            if ent_kind[e] == 0:
                for d in range(3):
                    row_body[i, d] += kw * abs(g[e, d]) * norm1
                    rowc_body[i, d] += c * abs(g[e, d]) * norm1
            else:
                for d in range(2):
                    row_point[i, d] += kw * abs(g[e, d]) * norm1
                    rowc_point[i, d] += c * abs(g[e, d]) * norm1


@njit(cache=True, inline="always")
def _contact_entries(
    i, body_q, vert_body, vert_point, vert_pos, vert_invm, node_pos, node_invm, node_w,
    node_seg, node_xi, seg_a, seg_b, c_node, c_seg, c_t, c_law, c_w, c_shift, law, ent_kind,
    ent_idx, ent_w, ent_rx, ent_ry,
):  # fmt: skip
    """Degrees of freedom of contact ``i`` (node side, then segment side), the stiffness
    k w of its spring and the coefficient of its dashpot (0 when undamped)."""
    n = c_node[i]
    px = node_pos[n, 0]
    py = node_pos[n, 1]
    sn = node_seg[n]
    xi = node_xi[n]
    s = c_seg[i]
    tc = min(max(c_t[i], 0.0), 1.0)
    n_ent = _side_entries(
        seg_a[sn], seg_b[sn], 1.0 - xi, xi, px, py, body_q, vert_body, vert_point,
        vert_pos, 1.0, 0, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
    )  # fmt: skip
    # the segment side acts at the node's periodic image facing it
    n_ent = _side_entries(
        seg_a[s], seg_b[s], 1.0 - tc, tc, px + c_shift[i], py, body_q, vert_body, vert_point,
        vert_pos, -1.0, n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
    )  # fmt: skip
    row = c_law[i]
    k = law[row, 0]
    gamma = law[row, 6] if row == 0 else law[row, 2]
    inv_m = node_invm[n] + (1.0 - tc) * vert_invm[seg_a[s]] + tc * vert_invm[seg_b[s]]
    c = 0.0
    if gamma > 0.0 and inv_m > 0.0:
        c = damping_coefficient(gamma, 1.0 / inv_m, k, c_w[i], node_w[n])
    return n_ent, k * c_w[i], c


@njit(cache=True, inline="always")
def _strip_entries(
    k, spring_a, spring_b, spring_l0, spring_ea, body_q, vert_body, vert_point, vert_pos,
    ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
):  # fmt: skip
    """Degrees of freedom of membrane strip segment ``k`` and its tangent plus geometric
    stiffness E h / l0 + |T| / l."""
    a = spring_a[k]
    b = spring_b[k]
    length = math.hypot(vert_pos[b, 0] - vert_pos[a, 0], vert_pos[b, 1] - vert_pos[a, 1])
    tension = spring_ea[k] * (length - spring_l0[k]) / spring_l0[k]
    stiffness = spring_ea[k] / spring_l0[k] + abs(tension) / length
    n_ent = _side_entries(
        a, a, 1.0, 0.0, vert_pos[a, 0], vert_pos[a, 1], body_q, vert_body, vert_point,
        vert_pos, 1.0, 0, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
    )  # fmt: skip
    n_ent = _side_entries(
        b, b, 1.0, 0.0, vert_pos[b, 0], vert_pos[b, 1], body_q, vert_body, vert_point,
        vert_pos, -1.0, n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
    )  # fmt: skip
    return n_ent, stiffness


@njit(cache=True)
def critical_time_step(
    body_q, body_invm, point_invm, vert_body, vert_point, vert_pos, vert_invm, node_pos,
    node_invm, node_w, node_seg, node_xi, seg_a, seg_b, c_node, c_seg, c_t, c_lost, c_law, c_w,
    c_shift, n_contacts, law, spring_a, spring_b, spring_l0, spring_ea, row_point0,
    rowc_point0,
):  # fmt: skip
    r"""Stable explicit step from the current contacts and strips (Gershgorin bounds).

    Every active contact adds a normal and a tangential spring of stiffness
    :math:`k w` (k of its law) and dashpot :math:`c` (the contact damping at that
    stiffness, :func:`damping_coefficient`); every strip segment an axial spring of tangent
    stiffness :math:`E h / \ell_0` plus its geometric stiffness :math:`|T| / \ell`.  In
    mass-scaled coordinates each spring is :math:`k\, g g^T` and each dashpot
    :math:`c\, g g^T`, with :math:`g` the kinematic vector over the degrees of freedom
    they move (rigid bodies: x, y, θ; deformable points: x, y; a contact's node and
    segment sides interpolate their vertices, the segment side up to the O(δ_n / L)
    moment couple).  The largest eigenvalues of :math:`M^{-1}K` and :math:`M^{-1}C` are
    bounded by the largest absolute row sums,
    :math:`\lambda_K \le \max_a \sum_{springs} k |g_a| \|g\|_1` and likewise
    :math:`\lambda_C`, and the step is the stability limit of kick-drift-kick with the
    damping evaluated at the half-step velocity,

    .. math:: \Delta t \le \frac{\sqrt{4 \lambda_K + \lambda_C^2} - \lambda_C}{\lambda_K}

    (:math:`2/\sqrt{\lambda_K}` undamped).  The contact damping is stiffness-proportional
    in effect (:math:`c \propto \sqrt{m_{eff} k}` per contact), so the highest mode is far
    more damped than γ: bounding :math:`\lambda_C` itself, not a damping ratio, is what
    keeps the step stable.  ``row_point0`` and ``rowc_point0`` (n_points, 2) hold the rows
    of the finite elements and of the absorbing layers
    (:func:`~labquake.solver.continuum._kernels.fem_row_sums`), to which the contacts and
    strips add theirs: Gershgorin row sums of a sum of matrices add, so one bound covers
    the whole model.  Returns ``inf`` without springs.
    """
    nb = body_q.shape[0]
    return _critical_time_step(
        body_q, body_invm, point_invm, vert_body, vert_point, vert_pos, vert_invm, node_pos,
        node_invm, node_w, node_seg, node_xi, seg_a, seg_b, c_node, c_seg, c_t, c_lost, c_law,
        c_w, c_shift, n_contacts, law, spring_a, spring_b, spring_l0, spring_ea,
        np.zeros((nb, 3)), row_point0.copy(), np.zeros((nb, 3)), rowc_point0.copy(),
        np.sqrt(body_invm), np.sqrt(point_invm), np.zeros(4, np.int64), np.zeros(4, np.int64),
        np.zeros(4), np.zeros(4), np.zeros(4), np.zeros((4, 3)),
    )  # fmt: skip


@njit(cache=True, _nrt=False, error_model="numpy")
def _critical_time_step(
    body_q, body_invm, point_invm, vert_body, vert_point, vert_pos, vert_invm, node_pos,
    node_invm, node_w, node_seg, node_xi, seg_a, seg_b, c_node, c_seg, c_t, c_lost, c_law, c_w,
    c_shift, n_contacts, law, spring_a, spring_b, spring_l0, spring_ea, row_body, row_point,
    rowc_body, rowc_point, sq_body, sq_point, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, g,
):  # fmt: skip
    """:func:`critical_time_step` with its scratch arrays passed in, so that it compiles
    without reference counting, its helpers inlined: 7.5x faster than with numba's
    incref/decref of the arrays handed to every helper call (as in the contact kernel)."""
    nb = body_q.shape[0]
    for i in range(n_contacts):
        if c_law[i] == 0 and c_lost[i] != 0:
            continue
        n_ent, kw, c = _contact_entries(
            i, body_q, vert_body, vert_point, vert_pos, vert_invm, node_pos, node_invm, node_w,
            node_seg, node_xi, seg_a, seg_b, c_node, c_seg, c_t, c_law, c_w, c_shift, law,
            ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
        )  # fmt: skip
        if c > 0.0:
            _gershgorin_add_both(n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, kw, c,
                                 sq_body, sq_point, row_body, row_point, rowc_body, rowc_point,
                                 g)  # fmt: skip
        else:
            _gershgorin_add(n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, kw, sq_body,
                            sq_point, row_body, row_point, g)  # fmt: skip
    for k in range(spring_a.shape[0]):
        n_ent, stiffness = _strip_entries(
            k, spring_a, spring_b, spring_l0, spring_ea, body_q, vert_body, vert_point,
            vert_pos, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
        )  # fmt: skip
        _gershgorin_add(
            n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, stiffness, sq_body, sq_point,
            row_body, row_point, g,
        )  # fmt: skip
    lam = 0.0
    lam_c = 0.0
    for b in range(nb):
        for d in range(3):
            lam = max(lam, row_body[b, d])
            lam_c = max(lam_c, rowc_body[b, d])
    for p in range(row_point.shape[0]):
        for d in range(2):
            lam = max(lam, row_point[p, d])
            lam_c = max(lam_c, rowc_point[p, d])
    if lam == 0.0:
        return np.inf
    return (math.sqrt(4.0 * lam + lam_c * lam_c) - lam_c) / lam


# -- the mass-scaled stiffness and damping operators (for the eigenvalue step bound) ---------


@njit(cache=True)
def _spring_apply(n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, kw, sq_body, sq_point,
                  x_body, x_point, y_body, y_point, g):  # fmt: skip
    """y += kw g (g . x) for one spring acting alike in x and y (mass-scaled)."""
    for direction in range(2):
        _gershgorin_vectors(direction, n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, sq_body,
                            sq_point, g)  # fmt: skip
        dot = 0.0
        for e in range(n_ent):
            i = ent_idx[e]
            if ent_kind[e] == 0:
                dot += g[e, 0] * x_body[i, 0] + g[e, 1] * x_body[i, 1] + g[e, 2] * x_body[i, 2]
            else:
                dot += g[e, 0] * x_point[i, 0] + g[e, 1] * x_point[i, 1]
        s = kw * dot
        for e in range(n_ent):
            i = ent_idx[e]
            if ent_kind[e] == 0:
                for d in range(3):
                    y_body[i, d] += s * g[e, d]
            else:
                for d in range(2):
                    y_point[i, d] += s * g[e, d]


@njit(cache=True)
def operator_apply(
    damping, x_body, x_point, y_body, y_point, body_q, body_invm, point_invm, vert_body,
    vert_point, vert_pos, vert_invm, node_pos, node_invm, node_w, node_seg, node_xi, seg_a,
    seg_b, c_node, c_seg, c_t, c_lost, c_law, c_w, c_shift, n_contacts, law, spring_a, spring_b,
    spring_l0, spring_ea, tri, dndx, area, lam, mu, beta, point_alpha, point_dashpot,
):  # fmt: skip
    """y = M^-1/2 K M^-1/2 x (``damping`` False) or M^-1/2 C M^-1/2 x (True).

    The same springs and dashpots as :func:`critical_time_step` (every active contact a
    spring k w, isotropic, and its dashpot; strips; the small-strain stiffness of the
    triangles, times β for their Rayleigh damping; the absorbing layers' α M and
    dashpots), applied rather than bounded, so that their largest eigenvalues can be
    computed (Lanczos).  Held degrees of freedom (inverse mass 0) drop out.
    """
    y_body[:, :] = 0.0
    y_point[:, :] = 0.0
    sq_body = np.sqrt(body_invm)
    sq_point = np.sqrt(point_invm)
    ent_kind = np.zeros(4, np.int64)
    ent_idx = np.zeros(4, np.int64)
    ent_w = np.zeros(4)
    ent_rx = np.zeros(4)
    ent_ry = np.zeros(4)
    g = np.zeros((4, 3))
    for i in range(n_contacts):
        if c_law[i] == 0 and c_lost[i] != 0:
            continue
        n_ent, kw, c = _contact_entries(
            i, body_q, vert_body, vert_point, vert_pos, vert_invm, node_pos, node_invm, node_w,
            node_seg, node_xi, seg_a, seg_b, c_node, c_seg, c_t, c_law, c_w, c_shift, law,
            ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
        )  # fmt: skip
        coef = c if damping else kw
        if coef > 0.0:
            _spring_apply(n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, coef, sq_body,
                          sq_point, x_body, x_point, y_body, y_point, g)  # fmt: skip
    if not damping:
        for k in range(spring_a.shape[0]):
            n_ent, stiffness = _strip_entries(
                k, spring_a, spring_b, spring_l0, spring_ea, body_q, vert_body, vert_point,
                vert_pos, ent_kind, ent_idx, ent_w, ent_rx, ent_ry,
            )  # fmt: skip
            _spring_apply(n_ent, ent_kind, ent_idx, ent_w, ent_rx, ent_ry, stiffness, sq_body,
                          sq_point, x_body, x_point, y_body, y_point, g)  # fmt: skip
    # triangles: f = A B^T D B u, u the unscaled displacement of the corners
    for e in range(tri.shape[0]):
        coef = beta[e] if damping else 1.0
        if coef == 0.0:
            continue
        exx = 0.0
        eyy = 0.0
        gxy = 0.0
        for c in range(3):
            p = tri[e, c]
            ux = sq_point[p] * x_point[p, 0]
            uy = sq_point[p] * x_point[p, 1]
            exx += dndx[e, c, 0] * ux
            eyy += dndx[e, c, 1] * uy
            gxy += dndx[e, c, 1] * ux + dndx[e, c, 0] * uy
        tr = exx + eyy
        sxx = lam[e] * tr + 2.0 * mu[e] * exx
        syy = lam[e] * tr + 2.0 * mu[e] * eyy
        sxy = mu[e] * gxy
        for c in range(3):
            p = tri[e, c]
            gx = dndx[e, c, 0]
            gy = dndx[e, c, 1]
            y_point[p, 0] += coef * area[e] * sq_point[p] * (sxx * gx + sxy * gy)
            y_point[p, 1] += coef * area[e] * sq_point[p] * (sxy * gx + syy * gy)
    if damping:
        for p in range(point_invm.shape[0]):
            if point_invm[p] == 0.0:
                continue
            y_point[p, 0] += point_alpha[p] * x_point[p, 0] + point_invm[p] * (
                point_dashpot[p, 0] * x_point[p, 0] + point_dashpot[p, 1] * x_point[p, 1]
            )
            y_point[p, 1] += point_alpha[p] * x_point[p, 1] + point_invm[p] * (
                point_dashpot[p, 1] * x_point[p, 0] + point_dashpot[p, 2] * x_point[p, 1]
            )
