"""Numba kernels of the explicit rigid-body dynamics (velocity Verlet) and its bookkeeping.

Only ``@njit(cache=True)`` functions live here; :mod:`labquake.solver.dynamics` drives them.
Generalised coordinates per body are ``(x, y, theta)``; forces ``(f_x, f_y, torque)``.
Force categories (axis 1 of ``body_fcat``): 0 contact elastic, 1 contact damping,
2 external (pressure), 3 global damping.
"""

import math

import numpy as np
from numba import njit

from ._contact_kernels import contact_forces

N_CAT = 4
# indices into the run accumulator ``work`` (cumulative, J/m)
W_BOND_CZM = 0
W_BOND_WALL = 1
W_DAMPING = 2
W_GLOBAL_DAMPING = 3
W_BOUNDARY = 4
W_PRESSURE = 5
W_CONTACT_BODY = 6
W_N = 7


@njit(cache=True)
def update_points(body_q, body_v, local, owner, pos, vel):
    """World position and velocity of points fixed in rigid bodies (vertices or nodes)."""
    for i in range(owner.shape[0]):
        b = owner[i]
        c = math.cos(body_q[b, 2])
        s = math.sin(body_q[b, 2])
        rx = c * local[i, 0] - s * local[i, 1]
        ry = s * local[i, 0] + c * local[i, 1]
        pos[i, 0] = body_q[b, 0] + rx
        pos[i, 1] = body_q[b, 1] + ry
        vel[i, 0] = body_v[b, 0] - body_v[b, 2] * ry
        vel[i, 1] = body_v[b, 1] + body_v[b, 2] * rx


@njit(cache=True)
def gather_point_forces(body_q, owner, pos, force, col, body_f):
    """Add point forces ``force[:, col:col+2]`` and their moments to their owner bodies."""
    for i in range(owner.shape[0]):
        b = owner[i]
        fx = force[i, col]
        fy = force[i, col + 1]
        body_f[b, 0] += fx
        body_f[b, 1] += fy
        body_f[b, 2] += (pos[i, 0] - body_q[b, 0]) * fy - (pos[i, 1] - body_q[b, 1]) * fx


@njit(cache=True)
def pressure_forces(press_seg, press_p, seg_a, seg_b, vert_pos, vert_f):
    """Follower pressure p on segments: force -p L n at mid-segment, half to each vertex."""
    for k in range(press_seg.shape[0]):
        s = press_seg[k]
        a = seg_a[s]
        b = seg_b[s]
        ex = vert_pos[b, 0] - vert_pos[a, 0]
        ey = vert_pos[b, 1] - vert_pos[a, 1]
        # outward normal times length is (ey, -ex) for counter-clockwise contours
        fx = -press_p[k] * ey
        fy = press_p[k] * ex
        vert_f[a, 0] += 0.5 * fx
        vert_f[a, 1] += 0.5 * fy
        vert_f[b, 0] += 0.5 * fx
        vert_f[b, 1] += 0.5 * fy


@njit(cache=True)
def compute_forces(
    body_q,
    body_v,
    body_invm,
    body_mass,
    body_fcat,
    vert_body,
    vert_local,
    vert_pos,
    vert_vel,
    node_body,
    node_local,
    node_pos,
    node_vel,
    seg_a,
    seg_b,
    seg_body,
    seg_next,
    seg_prev,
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
    n_contacts,
    law,
    press_seg,
    press_p,
    global_damping,
    node_f,
    vert_f,
    body_tcorr,
    acc,
):
    """Positions of points from the bodies, then all forces by category into ``body_fcat``."""
    update_points(body_q, body_v, vert_local, vert_body, vert_pos, vert_vel)
    update_points(body_q, body_v, node_local, node_body, node_pos, node_vel)
    stuck = contact_forces(
        node_pos, node_vel, vert_pos, vert_vel, seg_a, seg_b, seg_body, seg_next, seg_prev,
        node_body, body_v, body_invm, c_node, c_body, c_seg, c_t, c_dn, c_dt, c_pn, c_pt,
        c_damage, c_dmax, c_slip, c_lost, c_law, c_w, n_contacts, law, node_f, vert_f,
        body_tcorr, acc,
    )  # fmt: skip
    body_fcat[:, :, :] = 0.0
    for cat in range(2):
        fc = body_fcat[:, cat, :]
        gather_point_forces(body_q, node_body, node_pos, node_f, 2 * cat, fc)
        gather_point_forces(body_q, vert_body, vert_pos, vert_f, 2 * cat, fc)
        for b in range(body_q.shape[0]):
            fc[b, 2] += body_tcorr[b, cat]
    # the external category reuses the vertex scratch columns 0-1
    vert_f[:, 0:2] = 0.0
    pressure_forces(press_seg, press_p, seg_a, seg_b, vert_pos, vert_f)
    gather_point_forces(body_q, vert_body, vert_pos, vert_f, 0, body_fcat[:, 2, :])
    if global_damping > 0.0:
        for b in range(body_q.shape[0]):
            for d in range(3):
                if body_invm[b, d] > 0.0:
                    body_fcat[b, 3, d] = -global_damping * body_v[b, d] / body_invm[b, d]
    return stuck


@njit(cache=True)
def kinetic_energy(body_v, body_invm):
    e = 0.0
    for b in range(body_v.shape[0]):
        for d in range(3):
            if body_invm[b, d] > 0.0:
                e += 0.5 * body_v[b, d] ** 2 / body_invm[b, d]
    return e


@njit(cache=True)
def max_displacement(body_q, body_q_ref, body_radius):
    """Largest displacement of any body point since the reference configuration [m]."""
    m = 0.0
    for b in range(body_q.shape[0]):
        d = math.hypot(body_q[b, 0] - body_q_ref[b, 0], body_q[b, 1] - body_q_ref[b, 1])
        d += abs(body_q[b, 2] - body_q_ref[b, 2]) * body_radius[b]
        m = max(m, d)
    return m


@njit(cache=True)
def run_steps(
    n_steps,
    dt,
    rebuild_distance,
    body_q,
    body_v,
    body_invm,
    body_mass,
    body_fcat,
    body_fcat_old,
    body_q_ref,
    body_radius,
    vert_body,
    vert_local,
    vert_pos,
    vert_vel,
    node_body,
    node_local,
    node_pos,
    node_vel,
    seg_a,
    seg_b,
    seg_body,
    seg_next,
    seg_prev,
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
    n_contacts,
    law,
    press_seg,
    press_p,
    global_damping,
    node_f,
    vert_f,
    body_tcorr,
    acc,
    work,
    energy_out,
):
    """Advance up to ``n_steps`` velocity-Verlet steps.

    Kinematic bodies (``body_invm`` = 0 in a direction) move at their prescribed velocity.
    ``body_fcat`` must hold the forces of the current state on entry (and holds those of the
    final state on return).  Stops early, after a completed step, when a body has moved
    more than ``rebuild_distance`` since ``body_q_ref`` (the caller rebuilds the contact
    list).  ``energy_out[k]`` receives (kinetic, elastic CZM, elastic wall) after step k.

    Returns
    -------
    steps : int
        Steps done.
    stuck : int
        Segment walks that hit their limit (0 in sane runs).
    """
    nb = body_q.shape[0]
    stuck = 0
    half = 0.5 * dt
    for step in range(n_steps):
        # kick, drift
        for b in range(nb):
            for d in range(3):
                if body_invm[b, d] > 0.0:
                    f = (
                        body_fcat[b, 0, d]
                        + body_fcat[b, 1, d]
                        + body_fcat[b, 2, d]
                        + body_fcat[b, 3, d]
                    )
                    body_v[b, d] += half * f * body_invm[b, d]
        body_fcat_old[:, :, :] = body_fcat
        for b in range(nb):
            for d in range(3):
                body_q[b, d] += dt * body_v[b, d]
        stuck += compute_forces(
            body_q, body_v, body_invm, body_mass, body_fcat, vert_body, vert_local, vert_pos,
            vert_vel, node_body, node_local, node_pos, node_vel, seg_a, seg_b, seg_body,
            seg_next, seg_prev, c_node, c_body, c_seg, c_t, c_dn, c_dt, c_pn, c_pt, c_damage,
            c_dmax, c_slip, c_lost, c_law, c_w, n_contacts, law, press_seg, press_p,
            global_damping, node_f, vert_f, body_tcorr, acc,
        )  # fmt: skip
        # work of each force category over the step (trapezoid on forces, exact drift)
        for b in range(nb):
            for d in range(3):
                kin = body_invm[b, d] == 0.0  # prescribed motion in this direction
                dq = dt * body_v[b, d]
                fc = 0.5 * (body_fcat[b, 0, d] + body_fcat_old[b, 0, d]) * dq
                fd = 0.5 * (body_fcat[b, 1, d] + body_fcat_old[b, 1, d]) * dq
                fe = 0.5 * (body_fcat[b, 2, d] + body_fcat_old[b, 2, d]) * dq
                fg = 0.5 * (body_fcat[b, 3, d] + body_fcat_old[b, 3, d]) * dq
                work[W_CONTACT_BODY] -= fc
                work[W_DAMPING] -= fd
                work[W_GLOBAL_DAMPING] -= fg
                work[W_PRESSURE] += fe
                if kin:
                    work[W_BOUNDARY] -= fc + fd
        work[W_BOND_CZM] += acc[0]
        work[W_BOND_WALL] += acc[1]
        # second kick
        for b in range(nb):
            for d in range(3):
                if body_invm[b, d] > 0.0:
                    f = (
                        body_fcat[b, 0, d]
                        + body_fcat[b, 1, d]
                        + body_fcat[b, 2, d]
                        + body_fcat[b, 3, d]
                    )
                    body_v[b, d] += half * f * body_invm[b, d]
        if step < energy_out.shape[0]:
            energy_out[step, 0] = kinetic_energy(body_v, body_invm)
            energy_out[step, 1] = acc[2]
            energy_out[step, 2] = acc[3]
        if max_displacement(body_q, body_q_ref, body_radius) > rebuild_distance:
            return step + 1, stuck
    return n_steps, stuck


@njit(cache=True)
def critical_time_step(
    body_q, body_invm, node_pos, node_body, seg_body, c_node, c_seg, c_lost, c_law, c_w,
    n_contacts, k_czm, k_wall, gamma,
):  # fmt: skip
    r"""Guaranteed-stable explicit step from the current contacts (Gershgorin bound).

    Every active contact adds a normal and a tangential spring of stiffness
    :math:`k w`.  In mass-scaled coordinates each spring is :math:`k w\, g g^T` with
    :math:`g` its kinematic vector over the 6 degrees of freedom of the two bodies;
    the largest eigenvalue of :math:`M^{-1}K` is bounded by the largest absolute row sum,
    :math:`\lambda \le \max_a \sum_{springs} k w |g_a| \|g\|_1`, and the undamped limit
    :math:`2/\sqrt{\lambda}` is reduced by :math:`\sqrt{1+\xi^2} - \xi` for damping ratio
    :math:`\xi`.  Returns ``inf`` without active contacts.
    """
    nb = body_q.shape[0]
    row = np.zeros((nb, 3))
    sq = np.sqrt(body_invm)
    for i in range(n_contacts):
        if c_law[i] == 0 and c_lost[i] != 0:
            continue
        n = c_node[i]
        b1 = node_body[n]
        b2 = seg_body[c_seg[i]]
        k = k_czm if c_law[i] == 0 else k_wall
        kw = k * c_w[i]
        r1x = node_pos[n, 0] - body_q[b1, 0]
        r1y = node_pos[n, 1] - body_q[b1, 1]
        r2x = node_pos[n, 0] - body_q[b2, 0]
        r2y = node_pos[n, 1] - body_q[b2, 1]
        for direction in range(2):
            # any two orthogonal directions bound the normal/tangential pair
            ux = 1.0 if direction == 0 else 0.0
            uy = 1.0 - ux
            g0 = ux * sq[b1, 0]
            g1 = uy * sq[b1, 1]
            g2 = (r1x * uy - r1y * ux) * sq[b1, 2]
            h0 = ux * sq[b2, 0]
            h1 = uy * sq[b2, 1]
            h2 = (r2x * uy - r2y * ux) * sq[b2, 2]
            norm1 = abs(g0) + abs(g1) + abs(g2) + abs(h0) + abs(h1) + abs(h2)
            row[b1, 0] += kw * abs(g0) * norm1
            row[b1, 1] += kw * abs(g1) * norm1
            row[b1, 2] += kw * abs(g2) * norm1
            row[b2, 0] += kw * abs(h0) * norm1
            row[b2, 1] += kw * abs(h1) * norm1
            row[b2, 2] += kw * abs(h2) * norm1
    lam = 0.0
    for b in range(nb):
        for d in range(3):
            lam = max(lam, row[b, d])
    if lam == 0.0:
        return np.inf
    return 2.0 / math.sqrt(lam) * (math.sqrt(1.0 + gamma * gamma) - gamma)
