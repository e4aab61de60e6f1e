"""The fault stations' sampling kernel (see :mod:`labquake.solver.output.stations`), apart
from the output package so that the time loop (:mod:`labquake.solver.integration._dynamics_kernels`)
can call it without importing the file writers."""

import numpy as np
from numba import njit

from ..continuum._kernels import triangle_stress

__all__ = ["check_emptied", "fault_frame", "frame_of_moments", "sample_station", "sample_stations"]


# _nrt=False: no reference counting of the arrays handed to the inlined station sample for
# every station (see contact_forces); numpy's error model, as on the CUDA target: a station
# whose upper segment has shrunk to a point along the fault (s1 = s0) is a NaN sample, not
# a ZeroDivisionError out of the time loop
@njit(cache=True, _nrt=False, error_model="numpy")
def sample_stations(
    point_q, point_v, ref_q, origin, lower_a, lower_b, lower_xi, lower_chain, upper_chain,
    upper_j, adj_ptr, adj_tri, adj_w, weights, tri, dndx, lam, mu, corot, out_rate,
    out_slip, out_normal, out_shear, period=0.0,
):  # fmt: skip
    """One sample of every station into the ``out_*`` rows (n,); returns the monitored
    fault angle [rad] and the fault friction (Eq. 6).  Stations facing no upper frontier
    (slipped past its end) get NaN.  ``period`` > 0 (a fault periodic along it, at angle
    0): a station beyond either end of the upper chain faces the chain's image one period
    away.  The frame (:func:`fault_frame`), then each station (:func:`sample_station`, the
    stations independent of one another), then the friction's sums in station order."""
    theta, tx, ty, nx, ny, first = fault_frame(point_q, origin, lower_chain, upper_chain)
    num = 0.0
    den = 0.0
    for k in range(lower_a.shape[0]):
        st, sn = sample_station(
            k, point_q, point_v, ref_q, origin, lower_a, lower_b, lower_xi, upper_chain,
            upper_j, adj_ptr, adj_tri, adj_w, tri, dndx, lam, mu, corot, out_rate, out_slip,
            out_normal, out_shear, period, tx, ty, nx, ny, first,
        )  # fmt: skip
        num += weights[k] * st
        den += weights[k] * sn
    return theta, num / den if den != 0.0 else np.nan


@njit(cache=True, inline="always")
def fault_frame(point_q, origin, lower_chain, upper_chain):
    """The monitored fault's frame: its angle (the principal axis of the lower frontier's
    points), tangent, normal, and where the upper chain starts along it."""
    m = lower_chain.shape[0]
    cx = 0.0
    cy = 0.0
    for i in range(m):
        cx += point_q[lower_chain[i], 0]
        cy += point_q[lower_chain[i], 1]
    cx /= m
    cy /= m
    sxx = syy = sxy = 0.0
    for i in range(m):
        dx = point_q[lower_chain[i], 0] - cx
        dy = point_q[lower_chain[i], 1] - cy
        sxx += dx * dx
        syy += dy * dy
        sxy += dx * dy
    return frame_of_moments(sxx, syy, sxy, point_q, origin, upper_chain)


@njit(cache=True, inline="always")
def frame_of_moments(sxx, syy, sxy, point_q, origin, upper_chain):
    """:func:`fault_frame` from the lower frontier's second moments about its centroid
    (shared with the CUDA kernel, which adds the moments by a thread block)."""
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    tx = np.cos(theta)
    ty = np.sin(theta)
    # (periodic) where the upper chain starts along the fault
    first = (point_q[upper_chain[0], 0] - origin[0]) * tx + (
        point_q[upper_chain[0], 1] - origin[1]) * ty  # fmt: skip
    return theta, tx, ty, -ty, tx, first


@njit(cache=True, inline="always")
def sample_station(
    k, point_q, point_v, ref_q, origin, lower_a, lower_b, lower_xi, upper_chain, upper_j,
    adj_ptr, adj_tri, adj_w, tri, dndx, lam, mu, corot, out_rate, out_slip, out_normal,
    out_shear, period, tx, ty, nx, ny, first,
):  # fmt: skip
    """Station ``k``'s sample into row ``k`` of the ``out_*`` arrays (its walk along the
    upper chain kept in ``upper_j[k]``), in the fault frame; returns its shear and normal
    stress (for the friction's sums)."""
    n_up = upper_chain.shape[0]
    a = lower_a[k]
    b = lower_b[k]
    f = lower_xi[k]
    px = (1.0 - f) * point_q[a, 0] + f * point_q[b, 0]
    py = (1.0 - f) * point_q[a, 1] + f * point_q[b, 1]
    vlx = (1.0 - f) * point_v[a, 0] + f * point_v[b, 0]
    vly = (1.0 - f) * point_v[a, 1] + f * point_v[b, 1]
    ulx = px - (1.0 - f) * ref_q[a, 0] - f * ref_q[b, 0]
    uly = py - (1.0 - f) * ref_q[a, 1] - f * ref_q[b, 1]
    s = (px - origin[0]) * tx + (py - origin[1]) * ty
    if period > 0.0:
        s = first + (s - first) % period
    # walk the upper chain to the segment facing s
    j = upper_j[k]
    for _ in range(n_up):
        p0 = upper_chain[j]
        s0 = (point_q[p0, 0] - origin[0]) * tx + (point_q[p0, 1] - origin[1]) * ty
        if s < s0 and j > 0:
            j -= 1
            continue
        p1 = upper_chain[j + 1]
        s1 = (point_q[p1, 0] - origin[0]) * tx + (point_q[p1, 1] - origin[1]) * ty
        if s > s1 and j < n_up - 2:
            j += 1
            continue
        break
    upper_j[k] = j
    p0 = upper_chain[j]
    p1 = upper_chain[j + 1]
    s0 = (point_q[p0, 0] - origin[0]) * tx + (point_q[p0, 1] - origin[1]) * ty
    s1 = (point_q[p1, 0] - origin[0]) * tx + (point_q[p1, 1] - origin[1]) * ty
    g = (s - s0) / (s1 - s0)
    if g < -1e-9 or g > 1.0 + 1e-9:
        out_rate[k] = np.nan
        out_slip[k] = np.nan
    else:
        vux = (1.0 - g) * point_v[p0, 0] + g * point_v[p1, 0]
        vuy = (1.0 - g) * point_v[p0, 1] + g * point_v[p1, 1]
        uux = (1.0 - g) * (point_q[p0, 0] - ref_q[p0, 0]) + g * (point_q[p1, 0] - ref_q[p1, 0])
        uuy = (1.0 - g) * (point_q[p0, 1] - ref_q[p0, 1]) + g * (point_q[p1, 1] - ref_q[p1, 1])
        out_rate[k] = -((vux - vlx) * tx + (vuy - vly) * ty)
        out_slip[k] = -((uux - ulx) * tx + (uuy - uly) * ty)
    # continuum stress at the station's point (lower side)
    qxx = qyy = qxy = 0.0
    for i in range(adj_ptr[k], adj_ptr[k + 1]):
        e = adj_tri[i]
        exx, eyy, exy = triangle_stress(tri, dndx, lam, mu, corot, point_q, e)
        qxx += adj_w[i] * exx
        qyy += adj_w[i] * eyy
        qxy += adj_w[i] * exy
    # sigma n, then its components (tension-positive sigma)
    tnx = qxx * nx + qxy * ny
    tny = qxy * nx + qyy * ny
    sn = -(nx * tnx + ny * tny)
    st = -(tx * tnx + ty * tny)
    out_normal[k] = sn
    out_shear[k] = st
    return st, sn


def check_emptied(sampler) -> None:
    """Refuse to step on with station buffers that their ``on_full`` left full: the next
    sample would be written past their last row."""
    if sampler.full():
        raise ValueError(
            f"the station buffers are full ({sampler.capacity} rows) and their on_full "
            "left them so: the next sample would be written past their end; give the "
            "StationSampler an on_full that takes the rows out and sets count[0] = 0 (as "
            "the fault runner's does)"
        )
