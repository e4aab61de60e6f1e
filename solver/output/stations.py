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

from ..integration._station_kernels import sample_stations

__all__ = ["FaultStations", "StationSampler", "build_stations", "sample_stations"]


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
    if stop <= start:
        raise ValueError("the two frontiers do not overlap along the fault")
    if stop - start < spacing:
        raise ValueError(f"the station spacing (scene key 'station_spacing', by default the "
                         f"grain size) is {spacing!r} m; the frontiers face each other over "
                         f"{stop - start:.4g} m of the fault: expected a spacing below that")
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


class StationSampler:
    """Buffers that the time loop samples the stations into (every ``every`` steps of the
    run's global step count, :func:`~labquake.solver.integration._dynamics_kernels.run_steps`), set
    as ``Simulation.sampler``; ``on_full()`` is called when they are full (the fault
    runner appends them to the run file), and :meth:`sample_now` takes a sample from
    Python (a run's first state, a stage's last one off the sampling grid).

    Attributes
    ----------
    rate, slip, normal, shear : ndarray of shape (capacity, n_stations)
    time, theta, mu : ndarray of shape (capacity,)
        Sample time [s], monitored fault angle [rad], fault friction (Eq. 6).
    count : ndarray of int64, shape (1,)
        Rows filled.
    """

    def __init__(self, stations: FaultStations, every: int, period: float, capacity: int,
                 on_full=None):  # fmt: skip
        if int(every) < 1:
            raise ValueError(f"sampling interval is {every!r} steps; expected >= 1")
        self.stations, self.every, self.period = stations, int(every), float(period)
        n = stations.n
        self.rate, self.slip, self.normal, self.shear = (np.zeros((capacity, n)) for _ in range(4))
        self.time, self.theta, self.mu = (np.zeros(capacity) for _ in range(3))
        self.count = np.zeros(1, np.int64)
        self.on_full = on_full or (lambda: None)

    @property
    def capacity(self) -> int:
        return self.time.shape[0]

    def full(self) -> bool:
        return int(self.count[0]) == self.capacity

    def kernel_arrays(self):
        st = self.stations
        return (self.every, st.ref_q, np.asarray(st.origin, float), st.lower_a, st.lower_b,
                st.lower_xi, st.lower_chain, st.upper_chain, st.upper_j, st.adj_ptr,
                st.adj_tri, st.adj_w, np.asarray(st.weights, float), self.period, self.rate,
                self.slip, self.normal, self.shear, self.time, self.theta, self.mu,
                self.count)  # fmt: skip

    def sample_now(self, model, time: float) -> None:
        """One sample of the current state into the next row (the loop's kernel, from
        Python); calls ``on_full`` when that fills the buffers."""
        st, m, k = self.stations, model, int(self.count[0])
        theta, mu = sample_stations(
            m.point_q, m.point_v, st.ref_q, st.origin, st.lower_a, st.lower_b, st.lower_xi,
            st.lower_chain, st.upper_chain, st.upper_j, st.adj_ptr, st.adj_tri, st.adj_w,
            st.weights, m.tri, m.tri_dndx, m.tri_lam, m.tri_mu, m.corotational, self.rate[k],
            self.slip[k], self.normal[k], self.shear[k], self.period,
        )  # fmt: skip
        self.time[k], self.theta[k], self.mu[k] = time, theta, mu
        self.count[0] = k + 1
        if self.full():
            self.on_full()
