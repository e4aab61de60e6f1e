r"""Fault stations: slip rate, slip and fault stresses along the fault, sampled in numba.

Physics reference: Section IV of the seed paper (Eqs. 4-6) and the "Fault measurements"
notes of the project.  Stations sit at fixed material points of the lower half's continuum
frontier (the line between its continuum and its grain layer), spaced ``spacing`` along
the fault over the stretch where both halves have a frontier.  At each sample:

* the fault angle θ is monitored: the least-squares line through the lower frontier's
  points, tangent :math:`\hat t = (\cos\theta, \sin\theta)`, normal
  :math:`\hat n = (-\sin\theta, \cos\theta)` towards the upper half;
* each station's point p on the lower frontier faces the point of the upper frontier at
  the same along-fault coordinate :math:`(q - o)\cdot\hat t` (found by walking the upper
  chain from the last sample's segment: slip moves the facing point along it);
* ``slip_rate`` is the fault-parallel velocity jump, upper minus lower, positive in the
  sense of loading (the upper half sliding down the fault):
  :math:`V = -(v_{up} - v_{lo})\cdot\hat t`; ``slip`` is the displacement jump of the
  same two points, :math:`-(u_{up} - u_{lo})\cdot\hat t`, so it does not drift with the
  sampling interval;
* the stresses are the continuum's on the lower frontier, recovered at p (area-weighted
  mean of the triangles around its two frontier nodes, interpolated), projected with the
  monitored θ: ``normal_stress`` :math:`\sigma_{nn} = -\hat n\cdot\sigma\hat n`
  (compression positive, Eq. 4) and ``shear_stress``
  :math:`\sigma_{nt} = -\hat t\cdot\sigma\hat n` (positive in the sense of loading, Eq. 5
  with the paper's compression-positive stresses);
* the fault friction (Eq. 6, corrected) :math:`\mu = \int\sigma_{nt}\,dl / \int\sigma_{nn}\,dl`
  with tributary weights.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..continuum._kernels import triangle_stress

__all__ = ["FaultStations", "build_stations", "sample_stations"]


@dataclass
class FaultStations:
    """Station geometry (fixed) and the upper-chain walking state (``upper_j``).

    Attributes
    ----------
    x : ndarray of shape (n,)
        Along-fault position [m] from the fault's end on the sample's side x = 0.
    lower_a, lower_b, lower_xi : ndarray of shape (n,)
        Each station's material point: between lower-frontier points a and b at ξ.
    lower_chain, upper_chain : ndarray of int64
        Frontier points of each half ordered along the fault.
    upper_j : ndarray of int64, shape (n,)
        Segment of the upper chain facing each station at the last sample.
    ref_q : ndarray of shape (n_points, 2)
        Positions at the start (displacements are measured from them) [m].
    origin : ndarray of shape (2,)
        Fault-frame origin [m].
    adj_ptr, adj_tri, adj_w : ndarray
        CSR lists of the triangles (and weights) whose stresses make each station's.
    weights : ndarray of shape (n,)
        Tributary lengths [m] (for the integrals of Eq. 6).
    """

    x: np.ndarray
    lower_a: np.ndarray
    lower_b: np.ndarray
    lower_xi: np.ndarray
    lower_chain: np.ndarray
    upper_chain: np.ndarray
    upper_j: np.ndarray
    ref_q: np.ndarray
    origin: np.ndarray
    adj_ptr: np.ndarray
    adj_tri: np.ndarray
    adj_w: np.ndarray
    weights: np.ndarray

    @property
    def n(self) -> int:
        return self.x.size


def _ordered(points, q, origin, tangent):
    s = (q[points] - origin) @ tangent
    order = np.argsort(s, kind="stable")
    return points[order], s[order]


def build_stations(model, lower, upper, origin, angle_deg: float, spacing: float):
    """Stations along the fault between the frontiers of two half-sample continua.

    Parameters
    ----------
    model : Model
    lower, upper : ContinuumPart
        The half-samples' continua (their ``frontier_points``).
    origin : array_like of shape (2,)
        The fault-frame origin (the fault's end on x = 0) [m].
    angle_deg : float
        Fault angle [deg].
    spacing : float
        Station spacing [m].
    """
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"station spacing is {spacing!r}; expected a positive length [m]")
    origin = np.asarray(origin, float)
    a = np.radians(angle_deg)
    tangent = np.array([np.cos(a), np.sin(a)])
    q = model.point_q
    lo, s_lo = _ordered(np.asarray(lower.frontier_points), q, origin, tangent)
    up, s_up = _ordered(np.asarray(upper.frontier_points), q, origin, tangent)
    start, stop = max(s_lo[0], s_up[0]), min(s_lo[-1], s_up[-1])
    if stop - start < spacing:
        raise ValueError("the two frontiers do not overlap along the fault")
    n = int(np.floor((stop - start) / spacing))
    x = start + spacing * (np.arange(n) + 0.5) + 0.5 * ((stop - start) - n * spacing)
    k = np.clip(np.searchsorted(s_lo, x) - 1, 0, lo.size - 2)
    xi = (x - s_lo[k]) / (s_lo[k + 1] - s_lo[k])
    j = np.clip(np.searchsorted(s_up, x) - 1, 0, up.size - 2)
    # the triangles around each frontier point, area-weighted
    tri = model.tri
    area = model.tri_area
    ptr, idx, wts = [0], [], []
    for ka, kb, f in zip(lo[k], lo[k + 1], xi, strict=True):
        entries = {}
        for p, share in ((ka, 1.0 - f), (kb, f)):
            around = np.flatnonzero((tri == p).any(axis=1))
            total = area[around].sum()
            for e in around:
                entries[int(e)] = entries.get(int(e), 0.0) + share * area[e] / total
        idx.extend(entries)
        wts.extend(entries.values())
        ptr.append(len(idx))
    weights = np.full(n, spacing)  # uniform spacing: every station carries its spacing
    return FaultStations(
        x=x,
        lower_a=lo[k].astype(np.int64),
        lower_b=lo[k + 1].astype(np.int64),
        lower_xi=xi.astype(float),
        lower_chain=lo.astype(np.int64),
        upper_chain=up.astype(np.int64),
        upper_j=j.astype(np.int64),
        ref_q=q.copy(),
        origin=origin,
        adj_ptr=np.asarray(ptr, np.int64),
        adj_tri=np.asarray(idx, np.int64),
        adj_w=np.asarray(wts, float),
        weights=weights,
    )


@njit(cache=True)
def sample_stations(
    point_q, point_v, ref_q, origin, lower_a, lower_b, lower_xi, lower_chain, upper_chain,
    upper_j, adj_ptr, adj_tri, adj_w, weights, tri, dndx, lam, mu, corot, out_rate,
    out_slip, out_normal, out_shear, period=0.0,
):  # fmt: skip
    """One sample of every station into the ``out_*`` rows (n,); returns the monitored
    fault angle [rad] and the fault friction (Eq. 6).  Stations facing no upper frontier
    (slipped past its end) get NaN.  ``period`` > 0 (a fault periodic along it, at angle
    0): a station beyond either end of the upper chain faces the chain's image one period
    away."""
    # monitored fault angle: principal axis of the lower frontier's points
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
    theta = 0.5 * np.arctan2(2.0 * sxy, sxx - syy)
    tx = np.cos(theta)
    ty = np.sin(theta)
    nx = -ty
    ny = tx
    n_up = upper_chain.shape[0]
    num = 0.0
    den = 0.0
    for k in range(lower_a.shape[0]):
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
            first = (point_q[upper_chain[0], 0] - origin[0]) * tx + (
                point_q[upper_chain[0], 1] - origin[1]) * ty  # fmt: skip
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
        num += weights[k] * st
        den += weights[k] * sn
    return theta, num / den if den != 0.0 else np.nan
