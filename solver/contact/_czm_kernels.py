"""Numba kernels of the cohesive-zone contact law (docs/physics.md, "The cohesive-zone law").

Only ``@njit(cache=True)`` functions live here; :mod:`labquake.solver.contact.czm` wraps them.
``fastmath`` stays off so that the kernel agrees bit-for-bit with the pure-Python reference.
"""

import numpy as np
from numba import njit


@njit(cache=True, error_model="numpy")
def czm_law(dn, dt, k, p_lim, p_res, d_lim, d_res, d_loss, damage, d_max, slip, lost):
    """One evaluation of the normative law.

    Parameters
    ----------
    dn, dt : float
        Normal gap (opening > 0) and tangential gap [m].
    k, p_lim, p_res, d_lim, d_res, d_loss : float
        Law parameters [Pa/m, Pa, Pa, m, m, m]; ``d_lim = p_lim / k``.
    damage, d_max, slip : float
        Contact state: damage D [1], largest equivalent gap [m], tangential slip offset s [m].
    lost : bool
        Whether the contact was lost (or never touched).

    Returns
    -------
    p_n, p_t : float
        Normal stress (compression > 0) and tangential stress on the node [Pa].
    damage, d_max, slip, lost
        Updated state.
    k_n, k_t : float
        Current tangent-or-secant stiffness in each direction [Pa/m] (0 when no force acts),
        used for the contact damping.
    """
    if lost:
        if dn > 0.0:
            return 0.0, 0.0, damage, d_max, slip, True, 0.0, 0.0
        lost = False
        damage = 1.0
        slip = dt
    if damage < 1.0:
        d_eq = max(max(dn, 0.0), abs(dt))
        if d_eq > d_max:
            d_max = d_eq
            damage = min(max((d_max - d_lim) / (d_res - d_lim), 0.0), 1.0)
        if damage < 1.0:
            k_d = ((1.0 - damage) * p_lim + damage * p_res) / d_max
            if dn < 0.0:
                p_n = -k * dn
                k_n = k
            else:
                p_n = -k_d * dn
                k_n = k_d
            p_t = -k_d * dt
            return p_n, p_t, damage, d_max, slip, False, k_n, k_d
        cap = p_res / k
        slip = dt - min(max(dt, -cap), cap)
    # broken: purely cohesive
    if dn > d_loss:
        return 0.0, 0.0, damage, d_max, slip, True, 0.0, 0.0
    if dn <= 0.0:
        p_n = -k * dn
        k_n = k
    elif k * dn < p_res:
        p_n = -k * dn
        k_n = k
    else:
        p_n = -p_res
        k_n = 0.0
    trial = k * (dt - slip)
    k_t = k
    if abs(trial) > p_res:
        if trial > 0.0:
            slip = dt - p_res / k
        else:
            slip = dt + p_res / k
        k_t = 0.0
    p_t = -k * (dt - slip)
    return p_n, p_t, damage, d_max, slip, False, k_n, k_t


@njit(cache=True)
def czm_elastic_energy(dn, dt, k, p_lim, p_res, damage, d_max, slip, lost):
    """Recoverable energy per contact area [J/m^2] of a contact after its update.

    Intact or damaged bonds store the energy of the current secant (undamaged in
    compression); a broken contact stores the potential of ``-min(k dn, P_res)`` in the
    normal direction and the elastic part ``k (dt - s)^2 / 2`` in shear.
    """
    if lost:
        return 0.0
    if damage < 1.0:
        k_d = ((1.0 - damage) * p_lim + damage * p_res) / d_max
        if dn < 0.0:
            e = 0.5 * k * dn * dn
        else:
            e = 0.5 * k_d * dn * dn
        return e + 0.5 * k_d * dt * dt
    if dn <= 0.0 or k * dn <= p_res:
        e = 0.5 * k * dn * dn
    else:
        e = 0.5 * p_res * p_res / k + p_res * (dn - p_res / k)
    u = dt - slip
    return e + 0.5 * k * u * u


@njit(cache=True)
def czm_path(dn, dt, k, p_lim, p_res, d_res, d_loss, p_n, p_t, dmg, energy, work):
    """Evaluate the law along a gap path starting from an intact bond.

    Parameters
    ----------
    dn, dt : ndarray of shape (n,)
        Gap path [m].
    p_n, p_t, dmg, energy, work : ndarray of shape (n,)
        Output: stresses [Pa], damage [1], stored elastic energy [J/m^2] and cumulative work
        done on the bond [J/m^2] (trapezoidal rule in gap space, starting at zero gaps).
    """
    d_lim = p_lim / k
    damage = 0.0
    d_max = d_lim
    slip = 0.0
    lost = False
    w = 0.0
    pn_old = 0.0
    pt_old = 0.0
    dn_old = 0.0
    dt_old = 0.0
    for i in range(dn.shape[0]):
        pn, pt, damage, d_max, slip, lost, _kn, _kt = czm_law(
            dn[i], dt[i], k, p_lim, p_res, d_lim, d_res, d_loss, damage, d_max, slip, lost
        )
        p_n[i] = pn
        p_t[i] = pt
        dmg[i] = damage
        energy[i] = czm_elastic_energy(dn[i], dt[i], k, p_lim, p_res, damage, d_max, slip, lost)
        # the bond resists with -P_n along the opening and -P_t along the tangential gap
        w += -0.5 * (pn + pn_old) * (dn[i] - dn_old) - 0.5 * (pt + pt_old) * (dt[i] - dt_old)
        work[i] = w
        pn_old = pn
        pt_old = pt
        dn_old = dn[i]
        dt_old = dt[i]
    return np.int64(0)
