r"""Friction of the lab fault and the spatial structure of its stress ratio.

Apparent friction from the press (paper Eqs. 1–3, fault at :math:`\theta` to the
horizontal, compression positive):

.. math::

    \sigma_n = \frac{\sigma_1 + \sigma_3}{2} + \frac{\sigma_1 - \sigma_3}{2}\cos 2\theta,
    \qquad \tau = \frac{\sigma_1 - \sigma_3}{2}\sin 2\theta, \qquad \mu_{app} = \tau/\sigma_n .

Fault friction (Eq. 6 as corrected in docs/physics.md) from the stresses on the fault,
:math:`\mu = \int \sigma_{nt}\,dl \,/ \int \sigma_{nn}\,dl`, the integrals weighting each
station by its tributary length (half-way to each neighbour, clipped at the ends).

Stress heterogeneity (paper Fig. 11D): the autocorrelation along the fault of the anomaly
:math:`a_i` of :math:`r = \sigma_{nt}/\sigma_{nn}` (mean, or linear trend, removed),

.. math::

    C(h) = \frac{\sum_{i=0}^{N-1-h} a_i a_{i+h}}{\sum_{i=0}^{N-1} a_i^2},

with the correlation length the lag where :math:`C` first falls to :math:`1/e` (linear
interpolation between lags) or, with ``method="integral"``, the integral scale
:math:`\int_0^{h_0} C\,dh` up to the first zero crossing :math:`h_0` (trapezoidal).

Reference: Mollon, Aubry & Schubnel, laboratory earthquake simulations (the seed paper),
Sections IV–V; ``docs/physics.md`` (fault measurements).
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from labquake.data_schema import time_weights

from ._validate import as_float_array, as_scalar, check_choice

# the largest magnitudes of sigma1 and sigma3 this far apart suggest two units (a press's
# sigma1 / sigma3 stays below about a hundred; MPa beside Pa is a factor 1e6)
STRESS_RATIO_WARN = 1e4


def _fault_angle(theta_deg, stacklevel: int) -> float:
    """``theta_deg`` checked: in [0, 90] degrees; a warning at or below pi/2 (radians?)."""
    theta = as_scalar("theta_deg", theta_deg)
    if not 0.0 <= theta <= 90.0:
        raise ValueError(
            f"theta_deg is {theta!r}; expected the fault's angle to the horizontal in degrees, "
            "0 to 90"
        )
    if 0.0 < theta <= 0.5 * math.pi + 1e-12:
        warnings.warn(
            f"theta_deg is {theta!r}: a fault at {theta:.3g} degrees to the horizontal, or an "
            f"angle in radians ({math.degrees(theta):.4g} degrees)? theta_deg is in degrees",
            UserWarning, stacklevel=stacklevel,
        )  # fmt: skip
    return theta


def _check_stress_units(sigma1, sigma3, names=("sigma1", "sigma3")) -> None:
    """DataArrays (or anything with ``attrs``) whose ``units`` differ are refused."""
    u1 = getattr(sigma1, "attrs", {}).get("units")
    u3 = getattr(sigma3, "attrs", {}).get("units")
    if u1 is not None and u3 is not None and str(u1) != str(u3):
        raise ValueError(
            f"{names[0]} is in {u1!r} and {names[1]} in {u3!r}; expected both in the same "
            "unit (Pa)"
        )


def _warn_stress_ratio(s1, s3, stacklevel: int) -> None:
    a = float(np.nanmax(np.abs(s1))) if np.isfinite(s1).any() else 0.0
    b = float(np.nanmax(np.abs(s3))) if np.isfinite(s3).any() else 0.0
    if a > 0.0 and b > 0.0 and max(a / b, b / a) > STRESS_RATIO_WARN:
        warnings.warn(
            f"sigma1 reaches {a:.4g} and sigma3 {b:.4g}, a factor {max(a / b, b / a):.3g} "
            "apart: are they in the same unit (both Pa, or both MPa)?",
            UserWarning, stacklevel=stacklevel,
        )  # fmt: skip


def fault_stresses(sigma1, sigma3, theta_deg: float = 60.0):
    """Normal and shear stress [Pa] on a plane at ``theta_deg`` from the press stresses (Eqs. 1–2).

    Parameters
    ----------
    sigma1, sigma3 : array_like
        Axial and confining stress [Pa], compression positive (broadcast together).
    theta_deg : float, optional
        Angle of the fault with the horizontal [degrees], 60 for the sawcut samples.

    Returns
    -------
    sigma_n, tau : ndarray

    Raises
    ------
    ValueError
        ``theta_deg`` outside [0, 90], or ``sigma1`` and ``sigma3`` given as DataArrays whose
        ``units`` attributes differ.

    Warns
    -----
    UserWarning
        ``theta_deg`` at most π/2 (an angle in radians?), or the two stresses' largest
        magnitudes more than 10⁴ apart (one in MPa, the other in Pa?).
    """
    return _fault_stresses(sigma1, sigma3, theta_deg, stacklevel=3)


def _fault_stresses(sigma1, sigma3, theta_deg, stacklevel):
    """:func:`fault_stresses`, its warnings ``stacklevel`` frames up (the user's call)."""
    _check_stress_units(sigma1, sigma3)
    s1 = as_float_array("sigma1", sigma1, ndim=None, allow_nan=True)
    s3 = as_float_array("sigma3", sigma3, ndim=None, allow_nan=True)
    theta = math.radians(_fault_angle(theta_deg, stacklevel + 1))
    _warn_stress_ratio(s1, s3, stacklevel + 1)
    mean, half = 0.5 * (s1 + s3), 0.5 * (s1 - s3)
    return mean + half * math.cos(2 * theta), half * math.sin(2 * theta)


def friction_apparent(sigma1, sigma3, theta_deg: float = 60.0):
    """Apparent friction ``tau / sigma_n`` from the axial and confining stress (Eqs. 1–3).

    Parameters
    ----------
    sigma1, sigma3 : array_like
        Axial and confining stress [Pa], compression positive.
    theta_deg : float, optional
        Fault angle to the horizontal [degrees].

    Returns
    -------
    ndarray
        Friction [1], the broadcast shape of the inputs (NaN where an input is NaN).

    Raises
    ------
    ValueError
        Where the normal stress on the fault is not compressive (``sigma_n <= 0``).
    """
    sigma_n, tau = _fault_stresses(sigma1, sigma3, theta_deg, stacklevel=3)
    bad = sigma_n <= 0
    if np.any(bad):
        i = np.flatnonzero(np.ravel(bad))[0]
        raise ValueError(
            f"friction_apparent: normal stress on the fault must be compressive (> 0); entry "
            f"{i} has sigma_n={np.ravel(sigma_n)[i]!r} Pa (sigma1, sigma3 compression positive?)"
        )
    return tau / sigma_n


def _along_fault(name, values, x):
    a = as_float_array(name, values, ndim=None, allow_nan=True)
    if a.ndim not in (1, 2):
        raise ValueError(f"{name} must have dims (x,) or (time, x); got shape {a.shape}")
    return a


def _positions(x, values, n):
    if x is None and hasattr(values, "coords") and "x" in getattr(values, "coords", {}):
        x = values.coords["x"].values
    if x is None:
        return None
    x = as_float_array("x", x)
    if x.size != n:
        raise ValueError(f"x has {x.size} stations; the stresses have {n} along their last axis")
    if x.size > 1 and not np.all(np.diff(x) > 0):
        raise ValueError("x must be strictly increasing")
    return x


def friction_fault(shear_stress, normal_stress, x=None):
    """Fault friction ``integral(sigma_nt dl) / integral(sigma_nn dl)`` (Eq. 6 corrected).

    Parameters
    ----------
    shear_stress, normal_stress : array_like of shape (n_x,) or (n_time, n_x)
        sigma_nt and sigma_nn [Pa] (compression positive) at the stations; xarray
        DataArrays with an ``x`` coordinate provide ``x`` themselves.
    x : array_like of shape (n_x,), optional
        Station positions [m]; stations are weighted by their tributary length. Without
        positions the stations are taken as uniformly spaced (weights ½, 1, …, 1, ½, the
        tributary lengths of a uniform grid, docs/physics.md "Events").

    Returns
    -------
    float or ndarray of shape (n_time,)
        Friction [1]; NaN stations are left out of both integrals.
    """
    _check_stress_units(shear_stress, normal_stress, ("shear_stress", "normal_stress"))
    tau = _along_fault("shear_stress", shear_stress, x)
    sig = _along_fault("normal_stress", normal_stress, x)
    if tau.shape != sig.shape:
        raise ValueError(
            f"shear_stress has shape {tau.shape} and normal_stress {sig.shape}; expected equal"
        )
    pos = _positions(x, shear_stress, tau.shape[-1])
    w = time_weights(np.arange(tau.shape[-1], dtype=float) if pos is None else pos)
    if tau.shape[-1] == 1:
        w = np.ones(1)  # one station: its local friction
    valid = np.isfinite(tau) & np.isfinite(sig)
    num = np.where(valid, tau, 0.0) @ w
    den = np.where(valid, sig, 0.0) @ w
    with np.errstate(invalid="ignore", divide="ignore"):
        mu = np.where(den != 0, num / np.where(den != 0, den, 1.0), np.nan)
    return float(mu) if mu.ndim == 0 else mu


def _anomaly(shear_stress, normal_stress, x, detrend):
    _check_stress_units(shear_stress, normal_stress, ("shear_stress", "normal_stress"))
    tau = np.atleast_2d(_along_fault("shear_stress", shear_stress, x))
    sig = np.atleast_2d(_along_fault("normal_stress", normal_stress, x))
    if tau.shape != sig.shape:
        raise ValueError(
            f"shear_stress has shape {tau.shape} and normal_stress {sig.shape}; expected equal"
        )
    pos = _positions(x, shear_stress, tau.shape[-1])
    if pos is None:
        raise ValueError("x (station positions [m]) is required for a correlation length")
    dx = np.diff(pos)
    if pos.size < 3 or np.max(np.abs(dx - dx.mean())) > 1e-6 * dx.mean():
        raise ValueError("x must hold at least 3 uniformly spaced stations; resample the stresses")
    check_choice("detrend", detrend, ("mean", "linear"))
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = tau / sig
    if detrend == "mean":
        a = ratio - ratio.mean(axis=1, keepdims=True)
    else:
        u = (pos - pos.mean()) / (pos.max() - pos.mean())
        slope = (ratio - ratio.mean(axis=1, keepdims=True)) @ u / (u @ u)
        a = ratio - ratio.mean(axis=1, keepdims=True) - slope[:, None] * u
    return a, float(dx.mean())


def stress_ratio_autocorrelation(
    shear_stress, normal_stress, x, *, max_lag: int | None = None, detrend: str = "mean"
):
    """Autocorrelation along the fault of the stress ratio ``sigma_nt / sigma_nn``.

    Parameters
    ----------
    shear_stress, normal_stress : array_like of shape (n_x,) or (n_time, n_x)
        Stresses [Pa] at uniformly spaced stations.
    x : array_like of shape (n_x,)
        Station positions [m].
    max_lag : int, optional
        Largest lag in stations (default ``n_x - 1``).
    detrend : {"mean", "linear"}
        Remove the along-fault mean, or a linear trend (the long-wavelength finite-strain
        variation the paper notes in Fig. 11D).

    Returns
    -------
    lags : ndarray of shape (max_lag + 1,)
        Lags [m].
    acf : ndarray of shape (n_time, max_lag + 1)
        ``C(h)``; rows with a non-finite ratio are NaN.
    """
    a, dx = _anomaly(shear_stress, normal_stress, x, detrend)
    n = a.shape[1]
    max_lag = n - 1 if max_lag is None else min(int(max_lag), n - 1)
    bad = ~np.all(np.isfinite(a), axis=1)
    a = np.where(bad[:, None], 0.0, a)
    spec = np.fft.rfft(a, n=2 * n, axis=1)
    cov = np.fft.irfft(spec * np.conj(spec), n=2 * n, axis=1)[:, : max_lag + 1]
    with np.errstate(invalid="ignore", divide="ignore"):
        acf = cov / cov[:, :1]
    acf[bad | (cov[:, 0] <= 0)] = np.nan
    return dx * np.arange(max_lag + 1), acf


def correlation_length(
    shear_stress, normal_stress, x, *, method: str = "efold", detrend: str = "mean"
):
    """Correlation length [m] along the fault of ``sigma_nt / sigma_nn`` at each time.

    Parameters
    ----------
    shear_stress, normal_stress : array_like of shape (n_x,) or (n_time, n_x)
        Stresses [Pa] at uniformly spaced stations.
    x : array_like of shape (n_x,)
        Station positions [m].
    method : {"efold", "integral"}
        First lag where the autocorrelation reaches 1/e, or the integral scale up to the
        first zero crossing.
    detrend : {"mean", "linear"}
        See :func:`stress_ratio_autocorrelation`.

    Returns
    -------
    float or ndarray of shape (n_time,)
        NaN where the autocorrelation never reaches the level within the fault.
    """
    check_choice("method", method, ("efold", "integral"))
    lags, acf = stress_ratio_autocorrelation(shear_stress, normal_stress, x, detrend=detrend)
    dx = lags[1]
    level = math.exp(-1.0) if method == "efold" else 0.0
    below = acf <= level
    first = np.argmax(below, axis=1)
    found = below.any(axis=1) & np.all(np.isfinite(acf), axis=1)
    out = np.full(acf.shape[0], np.nan)
    for row in np.flatnonzero(found):
        h = first[row]
        c0, c1 = acf[row, h - 1], acf[row, h]
        frac = (c0 - level) / (c0 - c1)
        if method == "efold":
            out[row] = dx * (h - 1 + frac)
        else:
            # Trapezoids up to lag h-1, then the part of the last one above zero.
            area = acf[row, :h].sum() - 0.5 * (acf[row, 0] + acf[row, h - 1])
            out[row] = dx * (area + 0.5 * c0 * frac)
    ndim = np.ndim(np.asarray(shear_stress))
    return float(out[0]) if ndim == 1 else out


def friction_summary(history, smooth: int = 3):
    """First friction peak (fault friction, Eq. 6), the axial strain where it occurs, and
    the 10–90 % range of friction after it (the stick-slip range), loading stage only.

    The friction is first averaged over ``smooth`` consecutive history rows (a centred
    running mean; 3 rows are 4.65 µs on the demo): a sample rings by about ±0.03 in
    friction, and on the raw rows such a wiggle during the first rise (0.158, then 0.129)
    passed for the first drop.  The first peak is the first maximum, of at least half the
    record's largest, followed by a drop of at least 10 % of it (the first macroscopic
    slip); without such a drop, the maximum of the record.

    Parameters
    ----------
    history : xarray.Dataset
        A run file's ``history`` group (``stage``, ``friction_fault``, ``axial_strain``).
    smooth : int
        Rows of the running mean.

    Returns
    -------
    peak, strain, (low, high) : float, float, (float, float)
        NaN without a loading stage.  Rows whose friction or strain is NaN (missing) are
        left out before the running mean.
    """
    t_stage = np.asarray(history["stage"].values) >= 1
    mu = np.asarray(history["friction_fault"].values, float)[t_stage]
    eps = np.asarray(history["axial_strain"].values, float)[t_stage]
    known = np.isfinite(mu) & np.isfinite(eps)  # (a missing row: left out, not spread)
    mu, eps = mu[known], eps[known]
    if smooth > 1 and mu.size >= smooth:
        half = smooth // 2
        padded = np.pad(mu, (half, smooth - 1 - half), mode="edge")
        mu = np.convolve(padded, np.ones(smooth) / smooth, mode="valid")
    if mu.size == 0:
        return np.nan, np.nan, (np.nan, np.nan)
    top = np.maximum.accumulate(mu)
    real = top > max(0.1, 0.5 * float(np.nanmax(mu)))
    dropped = np.flatnonzero((mu < 0.9 * top) & real)  # a drop from a real peak
    i = int(np.argmax(mu[: dropped[0]])) if dropped.size else int(np.argmax(mu))
    after = mu[i:]
    lo, hi = np.percentile(after, [10, 90]) if after.size > 1 else (mu[i], mu[i])
    return float(mu[i]), float(eps[i]), (float(lo), float(hi))
