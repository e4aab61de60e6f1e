r"""Damage and shear profiles across the interface: thicknesses, growth rates and wear.

A profile :math:`f(z)` sampled at fault-normal positions :math:`z_j` is read as piecewise
linear.  The width of the band where it exceeds a level :math:`L` is the measure of
:math:`\{z : f(z) > L\}`, summed segment by segment with the crossings interpolated
linearly (``band="total"``), or only of the connected band around the maximum
(``band="central"``).  Damage thickness :math:`T_D`: :math:`L = 0.4` on the along-fault
averaged relative damage.  Shear thickness :math:`T_S`: :math:`L = 0.2 \max_z \dot\gamma`
on the time-averaged shear rate (paper Section VI, Fig. 17).

Growth rates are least-squares slopes on the mature stage (paper Eqs. 7 and 9, Eq. 9 read
as :math:`dT_S/dU`):

.. math::

    \dot T_D = \frac{dT_D}{d\varepsilon_1}, \qquad \dot T_S = \frac{dT_S}{dU},

with :math:`\varepsilon_1` the axial strain and :math:`U` the mean slip.  In SI,
:math:`\dot T_D` is in metres per unit strain, numerically the paper's µm per µstrain, and
:math:`\dot T_S` is dimensionless; the wear rate is :math:`10^6 \dot T_S` µm/m.  The
mature stage is found automatically as the last segment of a piecewise-linear
least-squares fit of up to three independent segments (elastic, transient and mature
stages, paper Fig. 15), the number of segments chosen by the Bayesian information
criterion; a user window replaces it.

Reference: Mollon, Aubry & Schubnel (seed paper), Section VI and Figs. 15–17;
``docs/physics.md`` (fault measurements).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from ._validate import as_float_array, as_paired_arrays, as_scalar, check_choice


def _positions(z, n):
    z = as_float_array("z", z)
    if z.size != n:
        raise ValueError(f"z has {z.size} points; the profile has {n} along its last axis")
    if z.size < 2 or not np.all(np.diff(z) > 0):
        raise ValueError("z must hold at least 2 strictly increasing positions [m]")
    return z


def _width_total(f, z, level):
    f0, f1, dz = f[:-1], f[1:], np.diff(z)
    above0, above1 = f0 > level, f1 > level
    crossing = above0 ^ above1
    part = np.divide(
        np.where(above0, f0 - level, f1 - level), np.abs(f1 - f0), out=np.zeros_like(f0),
        where=crossing,
    )  # fmt: skip
    frac = np.where(above0 & above1, 1.0, part)
    return float((frac * dz).sum())


def _width_central(f, z, level):
    peaks = np.flatnonzero(f == f.max())
    i = int(peaks[np.argmin(np.abs(z[peaks]))])
    if not f[i] > level:
        return 0.0
    lo = i
    while lo > 0 and f[lo - 1] > level:
        lo -= 1
    hi = i
    while hi < f.size - 1 and f[hi + 1] > level:
        hi += 1
    left = z[lo] if lo == 0 else z[lo] - (f[lo] - level) / (f[lo] - f[lo - 1]) * (z[lo] - z[lo - 1])
    right = (
        z[hi]
        if hi == f.size - 1
        else z[hi] + (f[hi] - level) / (f[hi] - f[hi + 1]) * (z[hi + 1] - z[hi])
    )
    return float(right - left)


def band_width(profile, z, level: float, band: str = "total"):
    """Width [m] of the region where a piecewise-linear profile exceeds ``level``.

    Parameters
    ----------
    profile : array_like of shape (n_z,) or (n_snapshot, n_z)
        Profile values at ``z``.
    z : array_like of shape (n_z,)
        Strictly increasing fault-normal positions [m].
    level : float
        Threshold.
    band : {"total", "central"}
        All of the region above ``level``, or the connected band around the maximum
        (the one closest to ``z = 0`` when several samples tie).

    Returns
    -------
    float or ndarray of shape (n_snapshot,)
        A band reaching the end of ``z`` is cut there.
    """
    check_choice("band", band, ("total", "central"))
    f = as_float_array("profile", profile, ndim=None)
    if f.ndim not in (1, 2):
        raise ValueError(f"profile must have dims (z,) or (snapshot, z); got shape {f.shape}")
    z = _positions(z, f.shape[-1])
    level = as_scalar("level", level)
    width = _width_total if band == "total" else _width_central
    if f.ndim == 1:
        return width(f, z, level)
    return np.array([width(row, z, level) for row in f])


def damage_thickness(profile, z, threshold: float = 0.4, *, band: str = "total"):
    """Damage thickness T_D [m]: width where the relative damage exceeds ``threshold``.

    Parameters
    ----------
    profile : array_like of shape (n_z,) or (n_snapshot, n_z)
        Along-fault averaged relative damage [1] across the interface.
    z : array_like of shape (n_z,)
        Fault-normal positions [m].
    threshold : float, optional
        0.4 in the paper.
    band : {"total", "central"}
        See :func:`band_width`.

    Returns
    -------
    float or ndarray of shape (n_snapshot,)

    Raises
    ------
    ValueError
        ``threshold`` not in (0, 1), or a profile outside [0, 1] (a damage in percent):
        either would give a width of the whole domain or of nothing.
    """
    threshold = as_scalar("threshold", threshold)
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"threshold must be a relative damage in (0, 1) (0.4 in the paper); "
                         f"got {threshold!r}")  # fmt: skip
    d = as_float_array("profile", profile, ndim=None, allow_nan=True)
    top = float(np.nanmax(d)) if d.size and not np.all(np.isnan(d)) else 0.0
    low = float(np.nanmin(d)) if d.size and not np.all(np.isnan(d)) else 0.0
    if top > 1.0 + 1e-9 or low < -1e-9:
        raise ValueError(f"profile holds relative damage from {low!r} to {top!r}; expected "
                         "values in [0, 1] (a damage in percent? divide it by 100)")  # fmt: skip
    return band_width(profile, z, threshold, band)


def shear_thickness(profile, z, fraction: float = 0.2, *, band: str = "total", reference=None):
    """Shear thickness T_S [m]: width where the shear rate exceeds ``fraction`` of its maximum.

    Parameters
    ----------
    profile : array_like of shape (n_z,) or (n_snapshot, n_z)
        Time-averaged shear rate [1/s] across the interface.
    z : array_like of shape (n_z,)
        Fault-normal positions [m].
    fraction : float, optional
        0.2 in the paper.
    band : {"total", "central"}
        See :func:`band_width`.
    reference : float or array_like of shape (n_snapshot,), optional
        The central maximum; default the maximum of each profile.

    Returns
    -------
    float or ndarray of shape (n_snapshot,)
        0 for a profile with no positive shear rate.
    """
    fraction = as_scalar("fraction", fraction, minimum=0.0, strict=True)
    if fraction > 1.0:
        raise ValueError(f"fraction must be a fraction of the maximum shear rate in (0, 1] "
                         f"(0.2 in the paper); got {fraction!r}")  # fmt: skip
    f = as_float_array("profile", profile, ndim=None)
    if f.ndim == 1:
        ref = f.max() if reference is None else as_scalar("reference", reference)
        return band_width(f, z, fraction * ref, band) if ref > 0 else 0.0
    ref = f.max(axis=-1) if reference is None else np.broadcast_to(reference, f.shape[:1])
    return np.array(
        [
            band_width(row, z, fraction * r, band) if r > 0 else 0.0
            for row, r in zip(f, ref, strict=True)
        ]
    )


def thickness_series(
    interface,
    *,
    threshold: float = 0.4,
    fraction: float = 0.2,
    band: str = "total",
    shear_window: int = 1,
) -> pd.DataFrame:
    """Damage and shear thickness at every snapshot of a run file's ``interface`` group.

    Parameters
    ----------
    interface : xarray.Dataset
        Dims ``(snapshot, z)`` with ``damage_profile`` and/or ``shear_rate_profile``,
        ``axial_strain`` and ``mean_slip`` on ``snapshot``, coordinates ``snapshot_time``, ``z``.
    threshold, fraction : float, optional
        Levels of :func:`damage_thickness` and :func:`shear_thickness`.
    band : {"total", "central"}
        See :func:`band_width`.
    shear_window : int, optional
        Average the shear-rate profiles over this many consecutive snapshots (trailing)
        before measuring T_S; 1 uses them as stored.

    Returns
    -------
    pandas.DataFrame
        One row per snapshot: ``snapshot_time`` [s], ``axial_strain`` [1], ``mean_slip`` [m],
        ``damage_thickness`` [m], ``shear_thickness`` [m] (the columns the Dataset allows),
        units in ``attrs["units"]``.
    """
    if "z" not in interface.variables:
        raise ValueError("interface lacks the coordinate 'z'")
    z = interface["z"].values
    out, units = {}, {}
    for name, unit in (("snapshot_time", "s"), ("axial_strain", "1"), ("mean_slip", "m")):
        if name in interface.variables:
            out[name], units[name] = np.asarray(interface[name].values, float), unit
    if "damage_profile" in interface:
        prof = interface["damage_profile"].transpose("snapshot", "z").values
        out["damage_thickness"] = damage_thickness(np.atleast_2d(prof), z, threshold, band=band)
        units["damage_thickness"] = "m"
    if "shear_rate_profile" in interface:
        prof = np.atleast_2d(interface["shear_rate_profile"].transpose("snapshot", "z").values)
        window = int(shear_window)
        if window < 1:
            raise ValueError(f"shear_window must be >= 1; got {shear_window!r}")
        if window > 1:
            csum = np.cumsum(np.vstack([np.zeros(prof.shape[1]), prof]), axis=0)
            lo = np.maximum(np.arange(prof.shape[0]) + 1 - window, 0)
            prof = (csum[1:] - csum[lo]) / (np.arange(1, prof.shape[0] + 1) - lo)[:, None]
        out["shear_thickness"] = shear_thickness(prof, z, fraction, band=band)
        units["shear_thickness"] = "m"
    if "damage_thickness" not in out and "shear_thickness" not in out:
        raise ValueError("interface has neither 'damage_profile' nor 'shear_rate_profile'")
    frame = pd.DataFrame(out)
    frame.attrs["units"] = units
    return frame


@dataclass(frozen=True)
class GrowthFit:
    """A linear growth ``y = intercept + rate * x`` on a stage of a series.

    Attributes
    ----------
    rate, rate_err : float
        Slope and its least-squares standard error (residuals taken as independent).
    intercept : float
        Value at ``x = 0``.
    start, stop : int
        The first fitted sample and one past the last, in the (finite) series.  On the
        mature stage every sample between them is fitted; with a window, those inside it
        (a series whose ``x`` turns back, as the axial strain does when a slip unloads the
        sample, can hold samples between them outside the window).
    x_start, x_end : float
        The fitted range of ``x``.
    n : int
        Number of samples fitted.
    """

    rate: float
    rate_err: float
    intercept: float
    start: int
    stop: int
    x_start: float
    x_end: float
    n: int


def _line(x, y):
    xm, ym = x.mean(), y.mean()
    sxx = float(((x - xm) ** 2).sum())
    slope = float(((x - xm) * (y - ym)).sum()) / sxx
    resid = y - ym - slope * (x - xm)
    s2 = float((resid**2).sum()) / max(x.size - 2, 1)
    return slope, math.sqrt(s2 / sxx), float(ym - slope * xm)


def _segment_sse(x, y):
    """``sse[i, j]``: residual sum of squares of a line through samples ``i:j``."""
    n = x.size
    x = (x - x.mean()) / (x.std() or 1.0)
    y = (y - y.mean()) / (y.std() or 1.0)
    sums = [np.concatenate([[0.0], np.cumsum(v)]) for v in (np.ones(n), x, y, x * x, x * y, y * y)]
    m, sx, sy, sxx, sxy, syy = (s[None, :] - s[:, None] for s in sums)
    with np.errstate(invalid="ignore", divide="ignore"):
        cxx = sxx - sx * sx / m
        cxy = sxy - sx * sy / m
        cyy = syy - sy * sy / m
        sse = np.where(cxx > 1e-12 * np.maximum(m, 1), cyy - cxy * cxy / cxx, cyy)
    return np.maximum(sse, 0.0)


def mature_stage(x, y, *, min_points: int = 5, max_segments: int = 3) -> int:
    """Index where the mature (last linear) stage of a series begins.

    A least-squares fit by up to ``max_segments`` independent lines (each of at least 2
    samples, the last of at least ``min_points``) is chosen by the Bayesian information
    criterion ``n ln(SSE/n) + (3 k - 1) ln n``; the mature stage is its last segment.
    """
    n = x.size
    min_points = max(2, int(min_points))
    if n < min_points:
        raise ValueError(f"the series has {n} samples; the mature stage needs {min_points}")
    sse = _segment_sse(x, y)
    # Noise-free data would send ln(SSE) to -inf for every model; the floor keeps the
    # comparison on the parameter penalty there.
    floor = 1e-10 * n

    def bic(total, k):
        return n * math.log(max(total, floor) / n) + (3 * k - 1) * math.log(n)

    best_score, best_start = bic(sse[0, n], 1), 0
    last = np.arange(2, n - min_points + 1)  # start of the last segment
    if max_segments >= 2 and last.size:
        two = sse[0, last] + sse[last, n]
        j = int(np.argmin(two))
        if bic(two[j], 2) < best_score:
            best_score, best_start = bic(two[j], 2), int(last[j])
    if max_segments >= 3 and n >= 4 + min_points:
        i = np.arange(2, n - min_points - 1)[:, None]
        j = np.arange(4, n - min_points + 1)[None, :]
        three = np.where(j - i >= 2, sse[0, i] + sse[i, j] + sse[j, n], np.inf)
        ii, jj = np.unravel_index(int(np.argmin(three)), three.shape)
        if bic(three[ii, jj], 3) < best_score:
            best_start = int(j[0, jj])
    return best_start


def linear_growth(x, y, *, window=None, min_points: int = 5) -> GrowthFit:
    """Slope of ``y`` against ``x`` on the mature stage, or on a user window of ``x``.

    Parameters
    ----------
    x, y : array_like of shape (n,)
        The series in time order (e.g. axial strain and damage thickness); NaN samples
        are dropped.  The mature stage is the series' last run of samples, in this order.
    window : (float, float), optional
        Fit the samples with ``window[0] <= x <= window[1]``, wherever they are in the
        series; default: the mature stage found by :func:`mature_stage`.
    min_points : int, optional
        Fewest samples fitted.

    Returns
    -------
    GrowthFit
    """
    x, y = as_paired_arrays(x, y)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if window is None:
        start, stop = mature_stage(x, y, min_points=min_points), x.size
        fitted = slice(start, stop)
    else:
        lo, hi = (as_scalar("window[0]", window[0]), as_scalar("window[1]", window[1]))
        inside = np.flatnonzero((x >= lo) & (x <= hi))
        if inside.size < max(2, min_points):
            raise ValueError(
                f"window {lo:g}..{hi:g} holds {inside.size} samples; need {max(2, min_points)}"
            )
        start, stop, fitted = int(inside[0]), int(inside[-1]) + 1, inside
    xs, ys = x[fitted], y[fitted]
    if np.ptp(xs) == 0:
        raise ValueError("x does not vary over the fitted stage; no growth rate exists")
    if np.ptp(ys) == 0:
        # a saturated band (T_D the whole layer): exactly no growth, not rounding residue
        # (the least-squares slope of a constant came out as 1e-33)
        return GrowthFit(0.0, 0.0, float(ys[0]), start, stop, float(xs.min()), float(xs.max()),
                         xs.size)  # fmt: skip
    rate, err, intercept = _line(xs, ys)
    return GrowthFit(rate, err, intercept, start, stop, float(xs.min()), float(xs.max()),
                     xs.size)  # fmt: skip


def _series(source, column, x_column):
    frame = source if isinstance(source, pd.DataFrame) else thickness_series(source)
    missing = [c for c in (column, x_column) if c not in frame.columns]
    if missing:
        raise ValueError(f"the thickness series lacks column(s) {missing}")
    return frame[x_column].to_numpy(float), frame[column].to_numpy(float)


def damage_rate(source, *, window=None, min_points: int = 5) -> GrowthFit:
    """dT_D/dε1 [m per unit strain, = µm/µstrain] on the mature stage (paper Eq. 7).

    ``source`` is an ``interface`` Dataset or a :func:`thickness_series` table; ``window``
    is an axial-strain range.
    """
    x, y = _series(source, "damage_thickness", "axial_strain")
    return linear_growth(x, y, window=window, min_points=min_points)


def shear_thickness_rate(source, *, window=None, min_points: int = 5) -> GrowthFit:
    """dT_S/dU [1] against the mean slip on the mature stage (paper Eq. 9); ``window`` in m."""
    x, y = _series(source, "shear_thickness", "mean_slip")
    return linear_growth(x, y, window=window, min_points=min_points)


def wear_rate(source, *, window=None, min_points: int = 5) -> float:
    """Wear rate [µm/m]: growth of the shear thickness per metre of slip, ``1e6 dT_S/dU``."""
    return 1e6 * shear_thickness_rate(source, window=window, min_points=min_points).rate
