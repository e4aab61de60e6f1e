"""Slow, obvious reference implementations of the contact kernels (for tests only)."""

from __future__ import annotations

import math

import numpy as np

from .czm import CZMParams, czm_step_reference


def contact_forces_reference(model, hist, czm: CZMParams, wall_k: float, wall_mu: float):
    """Body forces ``(n_bodies, 3)`` of all contacts, without segment walks.

    Every node that is not lost must project inside its current segment.  The contact law is
    :func:`~labquake.solver.czm.czm_step_reference`; the pair of forces acts at the node on
    both bodies; damping as in PHYSICS.md with the current stiffness.
    """
    q, v = model.body_q, model.body_v
    out = np.zeros((model.n_bodies, 3))

    def world(body, local):
        c, s = math.cos(q[body, 2]), math.sin(q[body, 2])
        r = np.array([c * local[0] - s * local[1], s * local[0] + c * local[1]])
        return q[body, :2] + r, r

    def velocity(body, r):
        return v[body, :2] + v[body, 2] * np.array([-r[1], r[0]])

    for i in range(hist.n):
        node, seg = int(hist.node[i]), int(hist.seg[i])
        b1, b2 = int(model.node_body[node]), int(model.seg_body[seg])
        p, r1 = world(b1, model.node_local[node])
        a, _ = world(b2, model.vert_local[model.seg_a[seg]])
        b, _ = world(b2, model.vert_local[model.seg_b[seg]])
        length = float(np.linalg.norm(b - a))
        tau = (b - a) / length
        normal = np.array([tau[1], -tau[0]])
        t = float((p - a) @ tau) / length
        if not 0.0 <= t <= 1.0:
            if hist.law[i] == 0 and hist.lost[i]:
                continue  # outside the segment the gap is a positive corner distance
            raise ValueError(f"contact {i}: node projects outside its segment (t={t})")
        dn = float((p - a) @ normal)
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
            gamma = czm.gamma
            if state["lost"] or (pn == 0.0 and pt == 0.0):
                kn = kt = 0.0
            elif state["D"] < 1:
                kd = ((1 - state["D"]) * czm.p_lim + state["D"] * czm.p_res) / state["d_max"]
                kn = czm.k if dn < 0 else kd
                kt = kd
            else:
                kn = czm.k if (dn <= 0 or czm.k * dn < czm.p_res) else 0.0
                kt = 0.0 if abs(czm.k * (dt - hist.slip[i])) > czm.p_res else czm.k
        else:
            gamma = czm.gamma
            if dn >= 0:
                pn = pt = kn = kt = 0.0
            else:
                pn = -wall_k * dn
                trial = wall_k * (dt - hist.slip[i])
                kn = wall_k
                kt = wall_k
                if abs(trial) > wall_mu * pn:
                    trial = math.copysign(wall_mu * pn, trial)
                    kt = 0.0
                pt = -trial
        f = w * (pn * normal + pt * tau)
        r2 = p - q[b2, :2]
        v_rel = velocity(b1, r1) - velocity(b2, r2)
        inv_m = model.body_invm[b1, 0] + model.body_invm[b2, 0]
        if gamma > 0 and inv_m > 0 and (kn > 0 or kt > 0):
            m_eff = 1.0 / inv_m
            cn = 2 * gamma * math.sqrt(m_eff * kn * w)
            ct = 2 * gamma * math.sqrt(m_eff * kt * w)
            f = f - cn * (v_rel @ normal) * normal - ct * (v_rel @ tau) * tau
        for body, r, sign in ((b1, r1, 1.0), (b2, r2, -1.0)):
            out[body, :2] += sign * f
            out[body, 2] += sign * (r[0] * f[1] - r[1] * f[0])
    return out
