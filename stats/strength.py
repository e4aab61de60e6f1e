r"""Strength of a triaxial sample: its peak, and the Mohr–Coulomb envelope of several.

A triaxial test's **peak strength** is the largest differential stress
:math:`q = \sigma_1 - \sigma_3` of its axial stage; :func:`peak_strength` reads it from a run
file's ``history`` with the axial and volumetric strains at the peak (the paper's Figure 2
compares them with Fredrich et al. 1989).  A peak is *reached* when q falls after it by a
share ``drop`` of itself (5 %) before the run ends; otherwise the sample was still
hardening (or flowing, ductile, at high confinement) and the largest q is only a lower
bound of its strength.

Peaks at several confinements define the **Mohr–Coulomb envelope**
:math:`\tau = c + \sigma_n \tan\varphi`.  In principal stresses (compression positive) it is
the straight line

.. math::

    \sigma_1 = \sigma_c + k\,\sigma_3, \qquad k = \frac{1 + \sin\varphi}{1 - \sin\varphi},
    \qquad \sigma_c = \frac{2 c \cos\varphi}{1 - \sin\varphi},

so :func:`mohr_coulomb_fit` fits :math:`\sigma_1` against :math:`\sigma_3` by ordinary least
squares and returns :math:`\varphi = \arcsin\frac{k - 1}{k + 1}` and
:math:`c = \sigma_c \frac{1 - \sin\varphi}{2\cos\varphi}` (Jaeger, Cook & Zimmerman,
*Fundamentals of Rock Mechanics*, 4th ed., §4.5).  Marble's envelope curves at high
confinement (the brittle–ductile transition), so a fit over a wide range of σ3 is a secant.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import as_float_array

__all__ = ["MohrCoulomb", "PeakStrength", "mohr_coulomb_fit", "peak_strength"]


@dataclass(frozen=True)
class PeakStrength:
    """The peak of a triaxial test's axial stage.

    Attributes
    ----------
    differential_stress : float
        Largest σ1 − σ3 of the axial stage [Pa].
    sigma1, sigma3 : float
        The stresses at the peak [Pa].
    axial_strain, volumetric_strain : float
        The strains at the peak [1] (shortening and dilatancy > 0).
    time : float
        When it came [s].
    reached : bool
        Whether σ1 − σ3 fell after it by ``drop`` of itself before the run's end (False:
        the largest value is a lower bound of the strength).
    """

    differential_stress: float
    sigma1: float
    sigma3: float
    axial_strain: float
    volumetric_strain: float
    time: float
    reached: bool


def peak_strength(history, drop: float = 0.05) -> PeakStrength:
    """The peak strength of a triaxial run from its ``history`` group (a Dataset with
    ``sigma1``, ``sigma3``, ``axial_strain``, ``stage``; ``volumetric_strain`` where it
    has one): the largest σ1 − σ3 over the rows of the axial stage (``stage == 1``),
    ``reached`` where σ1 − σ3 then falls below ``(1 - drop)`` times it.

    Raises ``ValueError`` for a history without an axial stage, naming what it has, or a
    ``drop`` outside (0, 1)."""
    if not 0.0 < drop < 1.0:
        raise ValueError(f"drop is {drop!r}; expected a share of the peak in (0, 1)")
    for name in ("sigma1", "sigma3", "axial_strain", "stage"):
        if name not in history:
            raise ValueError(f"history has no {name!r}; expected a triaxial run's history "
                             "(sigma1, sigma3, axial_strain, stage)")  # fmt: skip
    stage = np.asarray(history["stage"].values, float)
    axial = np.flatnonzero(stage == 1.0)
    if axial.size == 0:
        raise ValueError(f"history has no row of the axial stage (stage == 1) among its "
                         f"{stage.size} rows: the run ended in its isotropic stage")  # fmt: skip
    s1 = np.asarray(history["sigma1"].values, float)[axial]
    s3 = np.asarray(history["sigma3"].values, float)[axial]
    q = s1 - s3
    if not np.isfinite(q).any():
        raise ValueError("history's sigma1 - sigma3 is NaN in every row of the axial stage")
    i = int(np.nanargmax(q))
    row = axial[i]
    reached = bool(np.any(q[i + 1:] < (1.0 - drop) * q[i]))
    vol = (float(history["volumetric_strain"].values[row]) if "volumetric_strain" in history
           else math.nan)  # fmt: skip
    return PeakStrength(
        differential_stress=float(q[i]), sigma1=float(s1[i]), sigma3=float(s3[i]),
        axial_strain=float(history["axial_strain"].values[row]), volumetric_strain=vol,
        time=float(history["time"].values[row]), reached=reached,
    )  # fmt: skip


@dataclass(frozen=True)
class MohrCoulomb:
    """A Mohr–Coulomb envelope fitted to peak strengths (see the module).

    Attributes
    ----------
    friction_angle_deg : float
        φ [degrees].
    cohesion : float
        c [Pa].
    ucs : float
        σc, the intercept of σ1 against σ3 [Pa] (the unconfined strength the line gives).
    slope : float
        k = dσ1/dσ3 [1].
    friction_coefficient : float
        tan φ [1], the internal friction.
    n : int
        Peaks fitted.
    rms : float
        Root-mean-square residual of σ1 [Pa] (0 for two peaks).
    """

    friction_angle_deg: float
    cohesion: float
    ucs: float
    slope: float
    friction_coefficient: float
    n: int
    rms: float


def mohr_coulomb_fit(sigma3, sigma1) -> MohrCoulomb:
    """The Mohr–Coulomb envelope of peak strengths: σ1 = σc + k σ3 by least squares.

    Parameters
    ----------
    sigma3, sigma1 : array_like
        Confining stress and axial stress at each peak [Pa], compression positive (pairs;
        NaN pairs are left out).

    Raises
    ------
    ValueError
        Fewer than two distinct confinements, or a slope k ≤ 1 (σ1 − σ3 falling with σ3:
        no friction angle), naming the values.

    Notes
    -----
    Fit peaks that were reached (``PeakStrength.reached``): a lower bound of a
    strength pulls the line.  σc and c are returned as fitted, negative too (peaks whose
    line meets σ3 = 0 below zero).
    """
    s3 = as_float_array("sigma3", sigma3, allow_nan=True)
    s1 = as_float_array("sigma1", sigma1, allow_nan=True)
    if s3.shape != s1.shape:
        raise ValueError(f"sigma3 has {s3.size} values and sigma1 {s1.size}; expected pairs")
    ok = np.isfinite(s3) & np.isfinite(s1)
    s3, s1 = s3[ok], s1[ok]
    if np.unique(s3).size < 2:
        raise ValueError(f"a Mohr-Coulomb envelope needs peaks at two confinements at least; "
                         f"sigma3 = {np.unique(s3).tolist()}")  # fmt: skip
    a = np.column_stack([np.ones_like(s3), s3])
    (ucs, k), *_ = np.linalg.lstsq(a, s1, rcond=None)
    if not k > 1.0:
        raise ValueError(f"sigma1 rises with sigma3 at a slope k = {k:.4g} <= 1: the strength "
                         "sigma1 - sigma3 does not grow with confinement, no friction angle")
    sin_phi = (k - 1.0) / (k + 1.0)
    phi = math.asin(sin_phi)
    cohesion = ucs * (1.0 - sin_phi) / (2.0 * math.cos(phi))
    rms = float(np.sqrt(np.mean((s1 - (ucs + k * s3)) ** 2)))
    return MohrCoulomb(
        friction_angle_deg=math.degrees(phi), cohesion=float(cohesion), ucs=float(ucs),
        slope=float(k), friction_coefficient=math.tan(phi), n=int(s3.size), rms=rms,
    )  # fmt: skip
