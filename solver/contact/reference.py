"""Slow, obvious reference implementations of the force kernels (for tests only)."""

from __future__ import annotations

import math

import numpy as np

from .czm import CZMParams, czm_step_reference


def _vertex_state(model):
    """World position, velocity and translational inverse mass of every vertex."""
    q, v = model.body_q, model.body_v
    n = model.vert_body.size
    pos, vel, invm = np.zeros((n, 2)), np.zeros((n, 2)), np.zeros(n)
    for i in range(n):
        p = int(model.vert_point[i])
        if p >= 0:
            pos[i], vel[i], invm[i] = model.point_q[p], model.point_v[p], model.point_invm[p]
            continue
        b = int(model.vert_body[i])
        c, s = math.cos(q[b, 2]), math.sin(q[b, 2])
        loc = model.vert_local[i]
        r = np.array([c * loc[0] - s * loc[1], s * loc[0] + c * loc[1]])
        pos[i] = q[b, :2] + r
        vel[i] = v[b, :2] + v[b, 2] * np.array([-r[1], r[0]])
        invm[i] = model.body_invm[b, 0]
    return pos, vel, invm


def _rigid_owner(model, va, vb):
    """The rigid body owning both vertices, or None."""
    if model.vert_point[va] < 0 and model.vert_point[vb] < 0:
        if model.vert_body[va] == model.vert_body[vb]:
            return int(model.vert_body[va])
    return None


def _apply(model, out_body, out_point, vertex, force, pos):
    p = int(model.vert_point[vertex])
    if p >= 0:
        out_point[p] += force
        return
    b = int(model.vert_body[vertex])
    r = pos[vertex] - model.body_q[b, :2]
    out_body[b, :2] += force
    out_body[b, 2] += r[0] * force[1] - r[1] * force[0]


def contact_forces_reference(
    model, hist, czm: CZMParams, wall_k: float, wall_mu: float, membrane=None, gamma=None,
    tie=None, block=None,
):  # fmt: skip
    """Body forces ``(n_bodies, 3)`` and point forces ``(n_points, 2)`` of all contacts.

    No segment walks: every node that is not lost must project inside its current
    segment.  The contact law is :func:`~labquake.solver.contact.czm.czm_step_reference` for
    cohesive contacts and Coulomb friction with penalty ``wall_k``, ``wall_mu`` (plates)
    or ``membrane = (k, mu)`` (membrane contacts, law 2) or ``block = (k, mu)`` (continuum
    pairs, law 4); a linear unbreakable spring of stiffness ``tie`` for ties (law 3).
    Damping as in docs/physics.md with
    the current stiffness, on the velocity of the node relative to the segment's material
    point at the node (a rigid segment: its body's velocity there; a deformable one: the
    interpolated velocity at the projection plus the segment's rotation).  A rigid side
    takes the force at the node; a deformable segment takes it at the projection q,
    shared (1 - t, t), plus the couple of the moment (p - q) x (-f) across its two ends.

    Returns
    -------
    body_forces : ndarray of shape (n_bodies, 3)
    point_forces : ndarray of shape (n_points, 2)
    """
    pos, vel, invm = _vertex_state(model)
    out_b = np.zeros((model.n_bodies, 3))
    out_p = np.zeros((model.n_points, 2))
    q = model.body_q
    gamma = czm.gamma if gamma is None else gamma
    for i in range(hist.n):
        node, seg = int(hist.node[i]), int(hist.seg[i])
        own = int(model.node_seg[node])
        na, nb = int(model.seg_a[own]), int(model.seg_b[own])
        xi = float(model.node_xi[node])
        p = (1 - xi) * pos[na] + xi * pos[nb]
        v_node = (1 - xi) * vel[na] + xi * vel[nb]
        va, vb = int(model.seg_a[seg]), int(model.seg_b[seg])
        a, b = pos[va], pos[vb]
        length = float(np.linalg.norm(b - a))
        tau = (b - a) / length
        normal = np.array([tau[1], -tau[0]])
        t = float((p - a) @ tau) / length
        dn = float((p - a) @ normal)
        if not 0.0 <= t <= 1.0:
            if hist.law[i] == 0 and hist.lost[i]:
                continue  # outside the segment the gap is a positive corner distance
            if hist.law[i] in (0, 3):
                raise ValueError(f"contact {i}: node projects outside its segment (t={t})")
            # frictional: outside the partner unless behind the neighbouring face too
            nxt = int(model.seg_next[seg] if t > 1 else model.seg_prev[seg])
            if nxt < 0 or dn >= 0:
                continue
            c, d = pos[model.seg_a[nxt]], pos[model.seg_b[nxt]]
            e = (d - c) / np.linalg.norm(d - c)
            if (p - c) @ np.array([e[1], -e[0]]) >= 0:
                continue
            raise ValueError(f"contact {i}: frictional node behind a corner (t={t})")
        dt = float(hist.dt[i] + (t - hist.t[i]) * length)
        w = float(hist.w[i])
        if hist.law[i] == 0:
            state = {
                "D": float(hist.damage[i]),
                "d_max": float(hist.dmax[i]),
                "s": float(hist.slip[i]),
                "lost": bool(hist.lost[i]),
            }
            pn, pt = czm_step_reference(dn, dt, state, czm)
            # the dashpot's current stiffness: the state's after this update (a bond at a
            # gap of zero has its stiffness, no stress; one broken or touching again now
            # is elastic in shear unless this update slid it)
            if state["lost"]:
                kn = kt = 0.0
            elif state["D"] < 1:
                kd = ((1 - state["D"]) * czm.p_lim + state["D"] * czm.p_res) / state["d_max"]
                kn = czm.k if dn < 0 else kd
                kt = kd
            else:
                kn = czm.k if (dn <= 0 or czm.k * dn < czm.p_res) else 0.0
                kt = 0.0 if state["sliding"] else czm.k
        elif hist.law[i] == 3:
            pn, pt, kn, kt = -tie * dn, -tie * dt, tie, tie
        else:
            k_f, mu = {1: (wall_k, wall_mu), 2: membrane, 4: block}[int(hist.law[i])]
            if dn >= 0:
                pn = pt = kn = kt = 0.0
            else:
                pn = -k_f * dn
                trial = k_f * (dt - hist.slip[i])
                kn = kt = k_f
                if abs(trial) > mu * pn:
                    trial = math.copysign(mu * pn, trial)
                    kt = 0.0
                pt = -trial
        f = w * (pn * normal + pt * tau)
        q_pt = a + t * (b - a)
        seg_body = _rigid_owner(model, va, vb)
        if seg_body is not None:
            r2 = p - q[seg_body, :2]
            v_seg = model.body_v[seg_body, :2] + model.body_v[seg_body, 2] * np.array(
                [-r2[1], r2[0]]
            )
        else:
            e, dv = b - a, vel[vb] - vel[va]
            omega = float(e[0] * dv[1] - e[1] * dv[0]) / length**2
            r = p - q_pt
            v_seg = (1 - t) * vel[va] + t * vel[vb] + omega * np.array([-r[1], r[0]])
        v_rel = v_node - v_seg
        inv_m = (1 - xi) * invm[na] + xi * invm[nb] + (1 - t) * invm[va] + t * invm[vb]
        if gamma > 0 and inv_m > 0 and (kn > 0 or kt > 0):
            m_eff = 1.0 / inv_m
            # γ of the node's whole spring, shared by the sides as the weight w / node_w
            node_w = float(model.node_weight[node])
            cn = w / node_w * 2 * gamma * math.sqrt(m_eff * kn * node_w)
            ct = w / node_w * 2 * gamma * math.sqrt(m_eff * kt * node_w)
            f = f - cn * (v_rel @ normal) * normal - ct * (v_rel @ tau) * tau
        # node side: force f at p
        node_body = _rigid_owner(model, na, nb)
        if node_body is not None:
            r1 = p - q[node_body, :2]
            out_b[node_body, :2] += f
            out_b[node_body, 2] += r1[0] * f[1] - r1[1] * f[0]
        else:
            _apply(model, out_b, out_p, na, (1 - xi) * f, pos)
            _apply(model, out_b, out_p, nb, xi * f, pos)
        # segment side: -f at p
        if seg_body is not None:
            out_b[seg_body, :2] -= f
            out_b[seg_body, 2] -= r2[0] * f[1] - r2[1] * f[0]
        else:
            r = p - q_pt
            moment = -(r[0] * f[1] - r[1] * f[0])
            left = np.array([-tau[1], tau[0]])
            _apply(model, out_b, out_p, va, -(1 - t) * f - moment / length * left, pos)
            _apply(model, out_b, out_p, vb, -t * f + moment / length * left, pos)
    return out_b, out_p


def strip_forces_reference(model):
    """Forces of the membrane strips' axial springs on bodies and points, and their energy."""
    pos, _, _ = _vertex_state(model)
    out_b = np.zeros((model.n_bodies, 3))
    out_p = np.zeros((model.n_points, 2))
    energy = 0.0
    for a, b, l0, ea in zip(
        model.spring_a, model.spring_b, model.spring_l0, model.spring_ea, strict=True
    ):
        e = pos[b] - pos[a]
        ell = float(np.linalg.norm(e))
        tension = ea * (ell - l0) / l0
        energy += 0.5 * ea * (ell - l0) ** 2 / l0
        _apply(model, out_b, out_p, int(a), tension * e / ell, pos)
        _apply(model, out_b, out_p, int(b), -tension * e / ell, pos)
    return out_b, out_p, energy
