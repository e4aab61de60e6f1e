"""The contact dashpots integrated exactly, one after the other (split damping).

With ``Simulation(damping="split")`` the contact kernel leaves the dashpots out of the
forces and writes, per contact, the normal and tangential dashpot coefficients c_n, c_t
(the same numbers as the explicit path's, :func:`~labquake.solver.contact._kernels.
damping_coefficient`) and the contact normal into ``c_damp``.  After the velocity-Verlet
step, :func:`damp_contacts` then visits the contacts in the list's order and, for each, its
normal then its tangential dashpot, and integrates that dashpot alone exactly over the step.

One dashpot c along the unit direction u couples the degrees of freedom V of the node's
vertices and the segment's vertices through the kinematic vector G (the same map that sends
the contact's force to those vertices, the segment's moment couple included): its relative
velocity is v_u = G . V, its force -c v_u G, so with a = G^T M^-1 G (the contact's inverse
effective mass along u, rotations included),

    dv_u/dt = -c a v_u,    v_u(h) = v_u e^{-c a h},

which the impulse J = -c h v_u psi(c a h), psi(x) = (1 - e^{-x}) / x, applied as
M^-1 G J, gives exactly.  Each such update conserves linear and angular momentum (the
impulse acts on both sides, with its moment) and removes kinetic energy

    D = -J (v_u + a J / 2) = c h v_u^2 psi (1 - (1 - e^{-x}) / 2) >= 0,

whatever the step: this pass is stable for any h, so the step's stability limit is that of
the undamped springs (the contact damping does not enter the step bound; the finite
elements' Rayleigh damping and the absorbing layers stay explicit and still do).  For
c a h << 1 the impulse is the explicit -c v_u h to O(c a h).  The splitting (Verlet step,
then the dashpots one by one at the new positions; one pass per step, the half passes at
the end of a step and the start of the next merged) and the order of the contacts are the
scheme's error, measured against the explicit scheme in docs/solver.md.

Held directions (inverse mass 0) keep their velocity; the work the dashpot's impulse does
on them counts as boundary work, as for any force (``_work_and_kick``).  Points of a rigid
group (a plate) move as one in the group's free directions: there the group's total mass
is the one the impulse moves, and it moves every point of the group.
"""

import math

import numpy as np
from numba import njit, prange

from ..contact._kernels import N_LAWS, PRANGE_ONLY

W_DAMPING = N_LAWS  # (= _dynamics_kernels.W_DAMPING, W_BOUNDARY: the run's work entries)
W_BOUNDARY = N_LAWS + 2
MAX_ENTRIES = 4  # owners one dashpot moves: the node's two vertices and the segment's two


# 1/(k+1)! for k = 0..10: psi's Taylor coefficients in -x
_INV_FACT = tuple(1.0 / math.factorial(k + 1) for k in range(11))
_SQUARINGS = 8  # psi above 1/4: e^-x = (e^-y)^256, y = x / 256


@njit(cache=True, inline="always")
def _series(y):
    """sum_k (-y)^k / (k+1)! to k = 10 (Horner): psi(y) to 1e-16 relative for y <= 1/4."""
    acc = _INV_FACT[10]
    for k in range(9, -1, -1):
        acc = _INV_FACT[k] - y * acc
    return acc


@njit(cache=True, inline="always")
def psi(x):
    """(1 - e^-x) / x for x >= 0 (1 at 0), to 2e-15 relative (tested against ``expm1``).

    Written out instead of ``-math.expm1(-x) / x``: a libm call in a contact loop makes
    the processor save every live register around it.  Up to 1/4 the Taylor series; above,
    with y = x / 256, d = 1 - e^-y = y psi(y) from the series and 8 squarings of e^-y
    carried as d <- d (2 - d) (1 - e^2 = d (2 - d): no cancellation, and no branch on x,
    whose size varies from contact to contact); 1 / x beyond 36, where e^-x < 3e-16.
    """
    if x <= 0.25:
        return _series(x)
    if x > 36.0:
        return 1.0 / x
    y = x * (1.0 / 256.0)
    d = y * _series(y)  # 1 - e^-y
    for _ in range(_SQUARINGS):
        d = d * (2.0 - d)
    return d / x


@njit(cache=True, inline="always")
def _add_entry(n_ent, ent_kind, ent_idx, ent_g, kind, idx, gx, gy, gr):
    """Add the kinematic components (gx, gy, g_theta) of one vertex to its owner's entry,
    a new one if the owner has none yet; returns the number of entries."""
    for e in range(n_ent):
        if ent_kind[e] == kind and ent_idx[e] == idx:
            ent_g[e, 0] += gx
            ent_g[e, 1] += gy
            ent_g[e, 2] += gr
            return n_ent
    ent_kind[n_ent] = kind
    ent_idx[n_ent] = idx
    ent_g[n_ent, 0] = gx
    ent_g[n_ent, 1] = gy
    ent_g[n_ent, 2] = gr
    return n_ent + 1


@njit(cache=True, inline="always")
def _vertex_entry(
    v, fx, fy, n_ent, ent_kind, ent_idx, ent_g, vert_body, vert_point, vert_pos, body_q,
    point_group,
):  # fmt: skip
    """The entry of vertex ``v`` receiving the force (fx, fy) per unit impulse: a rigid
    body (kind 0: force and moment about its centre), a point (kind 1) or a rigid group of
    points (kind 2)."""
    p = vert_point[v]
    if p >= 0:
        g = point_group[p]
        if g >= 0:
            return _add_entry(n_ent, ent_kind, ent_idx, ent_g, 2, g, fx, fy, 0.0)
        return _add_entry(n_ent, ent_kind, ent_idx, ent_g, 1, p, fx, fy, 0.0)
    b = vert_body[v]
    rx = vert_pos[v, 0] - body_q[b, 0]
    ry = vert_pos[v, 1] - body_q[b, 1]
    return _add_entry(n_ent, ent_kind, ent_idx, ent_g, 0, b, fx, fy, rx * fy - ry * fx)


@njit(cache=True, inline="always")
def _entry_invm(e, d, ent_kind, ent_idx, body_invm, point_invm2, group_invm):
    i = ent_idx[e]
    if ent_kind[e] == 0:
        return body_invm[i, d]
    if d == 2:
        return 0.0
    if ent_kind[e] == 1:
        return point_invm2[i, d]
    return group_invm[i, d]


@njit(cache=True, inline="always")
def _entry_vel(e, d, ent_kind, ent_idx, ent_rep, body_v, point_v):
    if ent_kind[e] == 0:
        return body_v[ent_idx[e], d]
    if d == 2:
        return 0.0
    return point_v[ent_rep[e], d]


@njit(cache=True, inline="always")
def _rigid_arms(i, b1, b2, c_node, c_shift, node_pos, body_q):
    """Arms of a rigid pair's impulse: from the node's body to the node, from the segment's
    body to the node's image facing it."""
    n = np.uint64(c_node[i])
    x = node_pos[n, 0]
    y = node_pos[n, 1]
    return x - body_q[b1, 0], y - body_q[b1, 1], x + c_shift[i] - body_q[b2, 0], y - body_q[b2, 1]


@njit(cache=True, inline="always")
def _general_entries(
    i, ux, uy, c_node, c_seg, c_t, c_shift, node_va, node_vb, node_xi, node_pos, seg_a, seg_b,
    vert_body, vert_point, vert_pos, body_q, point_group, group_ptr, group_points, ent_kind,
    ent_idx, ent_rep, ent_g,
):  # fmt: skip
    """The owners a dashpot along u moves and its kinematic components on each (any mix of
    rigid bodies, points and rigid groups); returns their number."""
    n = c_node[i]
    j = c_seg[i]
    tc = min(max(c_t[i], 0.0), 1.0)
    xi = node_xi[n]
    a = seg_a[j]
    b = seg_b[j]
    ex = vert_pos[b, 0] - vert_pos[a, 0]
    ey = vert_pos[b, 1] - vert_pos[a, 1]
    inv_l2 = 1.0 / (ex * ex + ey * ey)
    # the node's image facing the segment and its arm from the segment's point under it
    rx = node_pos[n, 0] + c_shift[i] - (vert_pos[a, 0] + tc * ex)
    ry = node_pos[n, 1] - (vert_pos[a, 1] + tc * ey)
    # the segment side: -u at its point under the node plus the moment of the arm, as the
    # vertex couple kappa (e_y, -e_x) on a and its opposite on b (the contact kernel's map
    # of a force to the segment's vertices)
    kappa = -(rx * uy - ry * ux) * inv_l2
    n_ent = 0
    for slot in range(4):  # the node's two vertices, then the segment's
        if slot == 0:
            v, fx, fy = node_va[n], (1.0 - xi) * ux, (1.0 - xi) * uy
        elif slot == 1:
            v, fx, fy = node_vb[n], xi * ux, xi * uy
        elif slot == 2:
            v, fx, fy = a, -(1.0 - tc) * ux + kappa * ey, -(1.0 - tc) * uy - kappa * ex
        else:
            v, fx, fy = b, -tc * ux - kappa * ey, -tc * uy + kappa * ex
        n_ent = _vertex_entry(v, fx, fy, n_ent, ent_kind, ent_idx, ent_g, vert_body,
                              vert_point, vert_pos, body_q, point_group)  # fmt: skip
    for e in range(n_ent):  # a point of each group, for its (common) velocity
        if ent_kind[e] == 2:
            ent_rep[e] = group_points[group_ptr[ent_idx[e]]]
        else:
            ent_rep[e] = ent_idx[e]
    return n_ent


@njit(cache=True, inline="always")
def _prepare_one(
    i, h, c_damp, c_node, c_body, c_seg, c_t, c_shift, node_body, body_rigid, node_va, node_vb,
    node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q, body_invm,
    point_invm2, point_group, group_ptr, group_points, group_invm, ent_int, ent_g,
):  # fmt: skip
    """Contact ``i``'s impulse factors c h psi(c a h) and inverse effective masses a of its
    two dashpots, into ``c_damp[i, 4:6]`` and ``c_damp[i, 6:8]``: what does not depend on
    the velocities.  (At most 30 arguments: CPython passes a longer call as a tuple, which
    numba cannot inline.)"""
    ent_kind = ent_int[0]
    ent_idx = ent_int[1]
    ent_rep = ent_int[2]
    nx = c_damp[i, 2]
    ny = c_damp[i, 3]
    b1 = np.uint64(node_body[c_node[i]])
    b2 = np.uint64(c_body[i])
    rigid = body_rigid[b1] and body_rigid[b2] and b1 != b2
    r1x = r1y = r2x = r2y = 0.0
    if rigid:
        r1x, r1y, r2x, r2y = _rigid_arms(i, b1, b2, c_node, c_shift, node_pos, body_q)
    for direction in range(2):
        c = c_damp[i, direction]
        inv_a = 0.0
        if c > 0.0:
            ux = nx if direction == 0 else -ny
            uy = ny if direction == 0 else nx
            if rigid:
                m1 = r1x * uy - r1y * ux
                m2 = r2x * uy - r2y * ux
                inv_a = (body_invm[b1, 0] * ux * ux + body_invm[b1, 1] * uy * uy
                         + body_invm[b1, 2] * m1 * m1 + body_invm[b2, 0] * ux * ux
                         + body_invm[b2, 1] * uy * uy + body_invm[b2, 2] * m2 * m2)  # fmt: skip
            else:
                n_ent = _general_entries(
                    i, ux, uy, c_node, c_seg, c_t, c_shift, node_va, node_vb, node_xi,
                    node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q,
                    point_group, group_ptr, group_points, ent_kind, ent_idx, ent_rep, ent_g,
                )  # fmt: skip
                for e in range(n_ent):
                    for d in range(3):
                        im = _entry_invm(e, d, ent_kind, ent_idx, body_invm, point_invm2,
                                         group_invm)  # fmt: skip
                        inv_a += ent_g[e, d] * ent_g[e, d] * im
        c_damp[i, 4 + direction] = c * h * psi(c * inv_a * h)
        c_damp[i, 6 + direction] = inv_a


@njit(cache=True, error_model="numpy", _nrt=False)
def _prepare_range(
    i0, i1, h, c_damp, c_node, c_body, c_seg, c_t, c_shift, node_body, body_rigid, node_va,
    node_vb, node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q,
    body_invm, point_invm2, point_group, group_ptr, group_points, group_invm, ent_int, ent_g,
):  # fmt: skip
    if i0 < 0:  # (counted from 0 after the test: LLVM then knows i >= 0)
        return
    for k in range(i1 - i0):
        i = i0 + k
        if c_damp[i, 0] == 0.0 and c_damp[i, 1] == 0.0:
            continue
        _prepare_one(
            i, h, c_damp, c_node, c_body, c_seg, c_t, c_shift, node_body, body_rigid, node_va,
            node_vb, node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q,
            body_invm, point_invm2, point_group, group_ptr, group_points, group_invm, ent_int,
            ent_g,
        )  # fmt: skip


@njit(cache=True, inline="always")
def _damp_one(
    i, c_damp, c_node, c_body, c_seg, c_t, c_shift, node_body, body_rigid, node_va, node_vb,
    node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q, body_v,
    body_invm, point_v, point_invm2, point_group, group_ptr, group_points, group_invm,
    ent_int, ent_g,
):  # fmt: skip
    """Contact ``i``'s two dashpots, their impulses -c h psi(c a h) v_u from the prepared
    factors; returns the energy they dissipate and the work of their impulses on held
    directions."""
    ent_kind = ent_int[0]
    ent_idx = ent_int[1]
    ent_rep = ent_int[2]
    dissipated = 0.0
    boundary = 0.0
    nx = c_damp[i, 2]
    ny = c_damp[i, 3]
    # (indices loaded from memory as unsigned: no negative-index wrap, as the contact kernel)
    b1 = np.uint64(node_body[c_node[i]])
    b2 = np.uint64(c_body[i])
    if body_rigid[b1] and body_rigid[b2] and b1 != b2:
        # two rigid bodies (grain pairs, most contacts): the node's body takes the
        # impulse at the node, the segment's body its opposite at the node's image
        # (the vertex couple sums to that moment), as scalars
        r1x, r1y, r2x, r2y = _rigid_arms(i, b1, b2, c_node, c_shift, node_pos, body_q)
        for direction in range(2):
            if c_damp[i, direction] == 0.0:
                continue
            ux = nx if direction == 0 else -ny
            uy = ny if direction == 0 else nx
            m1 = r1x * uy - r1y * ux
            m2 = r2x * uy - r2y * ux
            vu = (body_v[b1, 0] * ux + body_v[b1, 1] * uy + body_v[b1, 2] * m1
                  - body_v[b2, 0] * ux - body_v[b2, 1] * uy - body_v[b2, 2] * m2)  # fmt: skip
            vu_held = 0.0
            if body_invm[b1, 0] == 0.0:
                vu_held += body_v[b1, 0] * ux
            if body_invm[b1, 1] == 0.0:
                vu_held += body_v[b1, 1] * uy
            if body_invm[b1, 2] == 0.0:
                vu_held += body_v[b1, 2] * m1
            if body_invm[b2, 0] == 0.0:
                vu_held -= body_v[b2, 0] * ux
            if body_invm[b2, 1] == 0.0:
                vu_held -= body_v[b2, 1] * uy
            if body_invm[b2, 2] == 0.0:
                vu_held -= body_v[b2, 2] * m2
            jimp = -c_damp[i, 4 + direction] * vu
            dissipated -= jimp * (vu + 0.5 * c_damp[i, 6 + direction] * jimp)
            boundary -= jimp * vu_held
            body_v[b1, 0] += body_invm[b1, 0] * ux * jimp
            body_v[b1, 1] += body_invm[b1, 1] * uy * jimp
            body_v[b1, 2] += body_invm[b1, 2] * m1 * jimp
            body_v[b2, 0] -= body_invm[b2, 0] * ux * jimp
            body_v[b2, 1] -= body_invm[b2, 1] * uy * jimp
            body_v[b2, 2] -= body_invm[b2, 2] * m2 * jimp
        return dissipated, boundary
    for direction in range(2):
        if c_damp[i, direction] == 0.0:
            continue
        ux = nx if direction == 0 else -ny  # u: the normal, then the tangent (-n_y, n_x)
        uy = ny if direction == 0 else nx
        n_ent = _general_entries(
            i, ux, uy, c_node, c_seg, c_t, c_shift, node_va, node_vb, node_xi, node_pos,
            seg_a, seg_b, vert_body, vert_point, vert_pos, body_q, point_group, group_ptr,
            group_points, ent_kind, ent_idx, ent_rep, ent_g,
        )  # fmt: skip
        vu = 0.0
        vu_held = 0.0
        for e in range(n_ent):
            for d in range(3):
                im = _entry_invm(e, d, ent_kind, ent_idx, body_invm, point_invm2, group_invm)
                vel = _entry_vel(e, d, ent_kind, ent_idx, ent_rep, body_v, point_v)
                vu += ent_g[e, d] * vel
                if im == 0.0:
                    vu_held += ent_g[e, d] * vel
        jimp = -c_damp[i, 4 + direction] * vu
        dissipated -= jimp * (vu + 0.5 * c_damp[i, 6 + direction] * jimp)
        boundary -= jimp * vu_held
        for e in range(n_ent):
            k = ent_idx[e]
            if ent_kind[e] == 0:
                for d in range(3):
                    body_v[k, d] += body_invm[k, d] * ent_g[e, d] * jimp
            elif ent_kind[e] == 1:
                for d in range(2):
                    point_v[k, d] += point_invm2[k, d] * ent_g[e, d] * jimp
            else:
                for d in range(2):
                    dv = group_invm[k, d] * ent_g[e, d] * jimp
                    if dv != 0.0:
                        for m in range(group_ptr[k], group_ptr[k + 1]):
                            point_v[group_points[m], d] += dv
    return dissipated, boundary


@njit(cache=True, error_model="numpy", _nrt=False)
def _damp_contacts(
    c_damp, c_node, c_body, c_seg, c_t, c_shift, n_contacts, node_body, body_rigid, node_va,
    node_vb, node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q, body_v,
    body_invm, point_v, point_invm2, point_group, group_ptr, group_points, group_invm, work,
    ent_int, ent_g,
):  # fmt: skip
    """The serial sweep of :func:`damp_contacts` over prepared contacts, with its scratch
    passed in (compiled without reference counting, as the contact kernel)."""
    # in the list's order, a fixed one: the same bits on every machine and thread count
    # (two or four interleaved runs of the list were 1.1-1.4 x slower on the demo: their
    # independent chains did not overlap enough to pay for their scattered reads)
    dissipated = 0.0
    boundary = 0.0
    for i in range(n_contacts):
        if c_damp[i, 0] != 0.0 or c_damp[i, 1] != 0.0:
            d_, b_ = _damp_one(
                i, c_damp, c_node, c_body, c_seg, c_t, c_shift, node_body, body_rigid, node_va,
                node_vb, node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos,
                body_q, body_v, body_invm, point_v, point_invm2, point_group, group_ptr,
                group_points, group_invm, ent_int, ent_g,
            )  # fmt: skip
            dissipated += d_
            boundary += b_
    work[W_DAMPING] += dissipated
    work[W_BOUNDARY] += boundary


@njit(cache=True, parallel=PRANGE_ONLY)
def damp_contacts(
    h, c_damp, c_node, c_body, c_seg, c_t, c_shift, n_contacts, node_body, body_rigid, node_va,
    node_vb, node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q, body_v,
    body_invm, point_v, point_invm2, point_group, group_ptr, group_points, group_invm, work,
    n_jobs,
):  # fmt: skip
    """Integrate every contact's normal and tangential dashpot (``c_damp[:, :4]``: c_n, c_t,
    n_x, n_y per contact, written by the contact kernel at the current positions) exactly
    over the step ``h``, contact after contact in a fixed order (see the module's text).

    First, for every contact, the parts of each impulse that do not depend on the
    velocities (its inverse effective mass a and the factor c h psi(c a h), into
    ``c_damp[:, 4:8]``), in ``n_jobs`` ranges on numba's threads (0: serial; a pure map:
    the same bits either way); then the sweep itself, serial.  ``point_invm2`` (n_points,
    2) is 0 on held directions; ``point_group`` the rigid group of each point (-1: none),
    ``group_invm`` (n_groups, 2) the inverse of a group's mass in its free directions (0 in
    its held ones); ``group_ptr``, ``group_points`` the groups in CSR form; ``node_body``
    each node's body, ``body_rigid`` whether a body has no vertex on a point.  Adds the
    energy the dashpots dissipate to ``work[W_DAMPING]`` and the work of their impulses on
    held directions (with the opposite sign: what the driver does) to ``work[W_BOUNDARY]``.
    The vertex and node positions must be the current ones; their velocities (derived from
    the bodies' and points') are neither read nor updated.
    """
    jobs = max(n_jobs, 1)
    ent_int = np.zeros((jobs, 3, MAX_ENTRIES), np.int64)  # owner kind, index, a point
    ent_g = np.zeros((jobs, MAX_ENTRIES, 3))
    if n_jobs == 0:
        # (np.int64: see _dynamics_kernels._ZERO)
        _prepare_range(
            np.int64(0), n_contacts, h, c_damp, c_node, c_body, c_seg, c_t, c_shift, node_body,
            body_rigid, node_va, node_vb, node_xi, node_pos, seg_a, seg_b, vert_body,
            vert_point, vert_pos, body_q, body_invm, point_invm2, point_group, group_ptr,
            group_points, group_invm, ent_int[0], ent_g[0],
        )  # fmt: skip
    else:
        for job in prange(n_jobs):
            _prepare_range(
                job * n_contacts // n_jobs, (job + 1) * n_contacts // n_jobs, h, c_damp,
                c_node, c_body, c_seg, c_t, c_shift, node_body, body_rigid, node_va, node_vb,
                node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos, body_q,
                body_invm, point_invm2, point_group, group_ptr, group_points, group_invm,
                ent_int[job], ent_g[job],
            )  # fmt: skip
    _damp_contacts(
        c_damp, c_node, c_body, c_seg, c_t, c_shift, n_contacts, node_body, body_rigid,
        node_va, node_vb, node_xi, node_pos, seg_a, seg_b, vert_body, vert_point, vert_pos,
        body_q, body_v, body_invm, point_v, point_invm2, point_group, group_ptr, group_points,
        group_invm, work, ent_int[0], ent_g[0],
    )  # fmt: skip
