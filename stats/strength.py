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

The rest of a triaxial curve, as the paper's Section II reads it (Figures 2 and 3):

* :func:`initial_modulus`: the slope of σ1 − σ3 against ε1 at small strain (0.02–0.1 %:
  past the seating of the plates, below any damage), the sample's elastic stiffness in
  plane strain, E/(1 − ν²) for an isotropic continuum;
* :func:`dilatancy`: the volumetric strain's turn from compaction (ε_V < 0 while the
  sample is elastic) to dilatancy (ε_V growing as cracks open), and how much the sample
  dilates after it, which falls as σ3 rises;
* :func:`damage_localization`: the share of the sample's damage carried by its most
  damaged tenth (by area): near 1 for failure on a few fractures with the rest intact,
  towards 0.1 for damage spread over the whole sample.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ._validate import as_float_array

__all__ = [
    "Dilatancy",
    "MohrCoulomb",
    "PeakStrength",
    "damage_localization",
    "dilatancy",
    "initial_modulus",
    "mohr_coulomb_fit",
    "peak_strength",
]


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


def _axial_rows(history, names):
    """The rows of the axial stage (``stage == 1``; every row where ``history`` has no
    ``stage``) of the variables ``names``, as float arrays."""
    for name in names:
        if name not in history:
            raise ValueError(f"history has no {name!r}; expected a triaxial run's history "
                             f"({', '.join(names)})")  # fmt: skip
    if "stage" in history:
        rows = np.flatnonzero(np.asarray(history["stage"].values, float) == 1.0)
    else:
        rows = np.arange(np.asarray(history[names[0]].values).shape[0])
    if rows.size == 0:
        raise ValueError("history has no row of the axial stage (stage == 1): the run ended "
                         "in its isotropic stage")  # fmt: skip
    return [np.asarray(history[name].values, float)[rows] for name in names]


def initial_modulus(history, strain_range=(2e-4, 1e-3)) -> float:
    """The initial (tangent) modulus of a triaxial curve [Pa]: the least-squares slope of
    σ1 − σ3 against ε1 over the axial stage's rows with ε1 inside ``strain_range`` (0.02 to
    0.1 % by default).

    Raises ``ValueError`` for fewer than 3 rows in the range (the history too coarse, or the
    run too short), naming the range and how many rows it holds."""
    lo, hi = (float(v) for v in strain_range)
    if not 0.0 <= lo < hi:
        raise ValueError(f"strain_range is {strain_range!r}; expected (low, high) with "
                         "0 <= low < high")  # fmt: skip
    s1, s3, e1 = _axial_rows(history, ("sigma1", "sigma3", "axial_strain"))
    sel = (e1 >= lo) & (e1 <= hi) & np.isfinite(s1 - s3)
    if sel.sum() < 3:
        raise ValueError(f"{int(sel.sum())} history rows of the axial stage have axial_strain "
                         f"in [{lo:g}, {hi:g}]; the initial modulus needs 3 at least (a "
                         "shorter history_interval, or a longer run)")  # fmt: skip
    x, y = e1[sel], (s1 - s3)[sel]
    slope, _ = np.polyfit(x, y, 1)
    return float(slope)


@dataclass(frozen=True)
class Dilatancy:
    """The volumetric response of a triaxial curve (compaction < 0, dilatancy > 0).

    Attributes
    ----------
    compaction : float
        The smallest volumetric strain of the axial stage [1] (its most compacted state;
        0 where the sample never compacts).
    onset_strain : float
        The axial strain where it came [1]: the onset of dilatancy (NaN where the sample
        is still compacting at the stage's last row).
    final : float
        The volumetric strain at the axial stage's last row [1].
    dilation : float
        ``final - compaction`` [1]: how much the sample dilated after its turn.
    """

    compaction: float
    onset_strain: float
    final: float
    dilation: float


def dilatancy(history) -> Dilatancy:
    """The compaction and dilatancy of a triaxial run's axial stage (its ``history``, with
    ``volumetric_strain`` and ``axial_strain``; the solver's volumetric strain is zero at
    the axial stage's start).

    A sample that never compacts (ε_V ≥ 0 throughout) has ``compaction`` 0 and turns at the
    stage's first row; one still compacting at its last row has not turned: its
    ``onset_strain`` is NaN and its ``dilation`` 0."""
    ev, e1 = _axial_rows(history, ("volumetric_strain", "axial_strain"))
    ok = np.flatnonzero(np.isfinite(ev))
    if ok.size == 0:
        raise ValueError("history's volumetric_strain is NaN in every row of the axial stage")
    i = int(np.nanargmin(ev))
    final = float(ev[ok[-1]])
    if not ev[i] < 0.0:  # never compacted: dilating (or at rest) from the start
        return Dilatancy(compaction=0.0, onset_strain=float(e1[ok[0]]), final=final,
                         dilation=final)  # fmt: skip
    low = float(ev[i])
    onset = float(e1[i]) if i != ok[-1] else math.nan  # (still compacting at the end)
    return Dilatancy(compaction=low, onset_strain=onset, final=final, dilation=final - low)


def damage_localization(damage, area, share: float = 0.1) -> float:
    """The share of a sample's damage carried by its most damaged grains covering ``share``
    of its area.

    The grains are ranked by relative damage (largest first) and taken until their area is
    ``share`` of the total (the last one in part); the result is their damage x area over
    the whole sample's.  Uniform damage gives ``share``; damage confined to less than
    ``share`` of the area gives 1.

    Parameters
    ----------
    damage, area : array_like
        Relative damage [1] and area [m²] of each grain (a snapshot of the ``grains``
        group and its ``area``).
    share : float
        The area share in (0, 1) (a tenth by default).

    Returns
    -------
    float
        In [share, 1]; NaN for an undamaged sample.
    """
    d = as_float_array("damage", damage)
    a = as_float_array("area", area)
    if d.shape != a.shape:
        raise ValueError(f"damage has {d.size} grains and area {a.size}; expected one each")
    if not 0.0 < share < 1.0:
        raise ValueError(f"share is {share!r}; expected an area share in (0, 1)")
    if (a <= 0).any():
        raise ValueError(f"area must be positive; grain {int(np.argmax(a <= 0))} has "
                         f"{float(a[a <= 0][0])!r}")  # fmt: skip
    total = float(np.sum(d * a))
    if not total > 0.0:
        return math.nan
    order = np.argsort(-d, kind="stable")
    d, a = d[order], a[order]
    cum = np.cumsum(a)
    budget = share * cum[-1]
    k = int(np.searchsorted(cum, budget))  # the grain that crosses the budget
    before = float(cum[k - 1]) if k else 0.0
    carried = float(np.sum(d[:k] * a[:k])) + d[k] * (budget - before)
    return carried / total
