r"""Profiles across the fault: along-fault averaged damage and time-averaged shear rate.

Physics reference: Section VI of the seed paper (Figures 15-17): "the profile of relative
damage across the interface is averaged along the whole fault", and shear-rate profiles
"result from a time-averaging of the grains velocities on a sufficient time window".

At a snapshot, every grain of both layers has a fault-normal position z (its centroid's
distance to the fault plane, the line midway between the two frontiers, with the monitored
fault angle) and a fault-parallel displacement since the previous snapshot.  In bins of
``dz`` across the fault:

* ``damage_profile``: the area-weighted mean relative damage of the grains in the bin (a bin
  without a grain centroid counts as intact, 0);
* ``shear_rate_profile``: :math:`-\partial \bar v_t / \partial z`, positive in the sense
  of loading like the slip rate, with :math:`\bar v_t` the area-weighted mean fault-parallel
  velocity of the bin averaged over the interval since the previous snapshot (displacement
  over time: exactly the time average of the velocity), interpolated across bins without a
  grain, its gradient by central differences.
"""

from __future__ import annotations

import numpy as np

__all__ = ["FaultProfiles"]


class FaultProfiles:
    """Binned profiles of the grain layers across a fault.

    Parameters
    ----------
    half_width : float
        Profiles span ``[-half_width, half_width]`` [m] (the two layers).
    dz : float
        Bin width [m].
    """

    def __init__(self, half_width: float, dz: float):
        n = max(2, int(np.ceil(2 * half_width / dz)))
        self.edges = np.linspace(-half_width, half_width, n + 1)
        self.z = 0.5 * (self.edges[1:] + self.edges[:-1])

    def measure(self, z, area, damage, tangential_displacement, interval):
        """``(damage_profile, shear_rate_profile)`` of grains at fault-normal positions
        ``z`` [m] with areas [m^2], damage [1] and fault-parallel displacements [m] over
        ``interval`` [s] (0: no shear-rate profile yet, NaN)."""
        idx = np.digitize(z, self.edges) - 1
        inside = (idx >= 0) & (idx < self.z.size)
        idx, a = idx[inside], area[inside]
        w = np.bincount(idx, a, minlength=self.z.size)
        with np.errstate(invalid="ignore", divide="ignore"):
            dmg = np.bincount(idx, a * damage[inside], minlength=self.z.size) / w
            filled = w > 0
            if interval > 0 and filled.sum() >= 2:
                v = np.bincount(idx, a * tangential_displacement[inside],
                                minlength=self.z.size) / w / interval  # fmt: skip
                v = np.interp(self.z, self.z[filled], v[filled])
                rate = -np.gradient(v, self.z)
            else:
                rate = np.zeros(self.z.size)
        dmg[w == 0] = 0.0
        return dmg, rate
