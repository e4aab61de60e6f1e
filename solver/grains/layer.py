"""The discrete layer along a fault: grains tessellated in the fault's own frame.

Physics reference: Section III and Figure 7 of the seed paper: "in the first 200 µm of the
sub-surface of each half-sample [...] the numerical representation is switched to a
discrete one".  The layer is a band of length L (along the fault) and thickness T (across
it), tessellated as the rectangle ``[0, L] x [0, T]`` (so its straight sides are exact in
the fault frame, whatever the fault's angle), then rotated by the fault angle and placed.
In the fault frame the fault plane is ``y = 0``; a layer lies below it (``[0, L] x [-T, 0]``,
the lower half-sample's) or above it (``[0, L] x [0, T]``).  Its far side, ``y = -T`` or
``y = T``, is the *frontier* the continuum is tied to; the mesh of the continuum is built
on the same line, so tessellation and mesh share it exactly (to the round-off of one
rotation).
"""

from __future__ import annotations

import numpy as np

from ..model import Model, build_model, transform_model
from .tessellation import generate_tessellation

__all__ = ["fault_frame", "grain_layer"]


def fault_frame(angle_deg: float, origin=(0.0, 0.0)):
    """Unit tangent, unit normal (tangent turned +90°) and origin of a fault frame."""
    a = np.radians(angle_deg)
    t = np.array([np.cos(a), np.sin(a)])
    return t, np.array([-t[1], t[0]]), np.asarray(origin, float)


def grain_layer(
    length: float,
    thickness: float,
    grain_size: float,
    density: float,
    *,
    angle_deg: float = 0.0,
    origin=(0.0, 0.0),
    side: str = "below",
    seed: int = 0,
    lloyd_iterations: int = 10,
) -> Model:
    """Bonded grains filling a band along a fault, without plates.

    Parameters
    ----------
    length, thickness : float
        Band size L along and T across the fault [m].
    grain_size : float
        Mean grain size d [m].
    density : float
        Grain density [kg/m^3].
    angle_deg : float
        Angle of the fault (the band's length) from the x axis [deg].
    origin : array_like of shape (2,)
        World position of the fault-frame origin, the start of the fault plane [m].
    side : {"below", "above"}
        Which side of the fault plane the band fills (below: towards the fault frame's
        -y, i.e. the tangent turned -90°).
    seed : int
        Tessellation seed.

    Returns
    -------
    Model
        Grains only (``n_grains`` bodies); the frontier is the line at ``∓T`` from the
        fault plane.
    """
    if side not in ("below", "above"):
        raise ValueError(f"side is {side!r}; expected 'below' or 'above'")
    tess = generate_tessellation(length, thickness, grain_size, seed,
                                 lloyd_iterations=lloyd_iterations)  # fmt: skip
    model = build_model(tess, density, plates=False)
    if side == "below":
        model.body_q[:, 1] -= thickness
    return transform_model(model, angle_deg, origin)
