r"""Scaling relations between event measures, and inter-event time statistics.

Power laws :math:`y = A x^\alpha` are fitted by ordinary least squares on
:math:`\log_{10} y = \log_{10} A + \alpha \log_{10} x`, with the usual standard errors

.. math::

    \hat\alpha = \frac{S_{XY}}{S_{XX}}, \quad
    \sigma_\alpha = \frac{s}{\sqrt{S_{XX}}}, \quad
    \sigma_{\log A} = s \sqrt{\frac1n + \frac{\bar X^2}{S_{XX}}}, \quad
    s^2 = \frac{\sum_i r_i^2}{n - 2},

(:math:`X = \log_{10} x`, :math:`S` centred sums, :math:`r_i` residuals); with the exponent
fixed only :math:`\log_{10} A` is fitted (:math:`s^2` over :math:`n - 1`).  The catalogue
relations are moment against duration and against extent, and stress drop against moment.

Inter-event times :math:`\Delta t` are fitted by a gamma density
:math:`f(\Delta t) = \Delta t^{k-1} e^{-\Delta t/\theta} / (\Gamma(k)\theta^k)` by maximum
likelihood: :math:`\ln k - \psi(k) = \ln \overline{\Delta t} - \overline{\ln \Delta t}`,
:math:`\theta = \overline{\Delta t}/k`, standard errors from the inverse Fisher information
:math:`n\,[[\psi'(k), 1/\theta], [1/\theta, k/\theta^2]]`.  :math:`k = 1` is a Poisson
process; :math:`k < 1` is clustering (Corral 2004).

References
----------
Draper, N. R. & Smith, H. (1998), Applied Regression Analysis, 3rd ed., Wiley, ch. 1.
Corral, Á. (2004), Phys. Rev. Lett. 92, 108501 (universal inter-event time distributions).
Choi, S. C. & Wette, R. (1969), Technometrics 11(4), 683–690 (gamma maximum likelihood).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import special

from labquake.data_schema.catalog_io import in_schema_units

from ._validate import as_float_array, as_paired_arrays

SCALING_RELATIONS: dict[str, tuple[str, str]] = {
    "moment_duration": ("duration", "moment"),
    "moment_extent": ("extent", "moment"),
    "stress_drop_moment": ("moment", "stress_drop"),
}
"""Catalogue relations fitted by :func:`scaling_relations`: name -> (x column, y column)."""


@dataclass(frozen=True)
class PowerLawFit:
    """A fitted power law ``y = prefactor * x**exponent``.

    Attributes
    ----------
    exponent, exponent_err : float
        The exponent and its standard error (0 when fixed).
    log10_prefactor, log10_prefactor_err : float
        ``log10`` of the prefactor (in the SI units of x and y) and its standard error.
    n : int
        Number of (x, y) pairs used.
    scatter : float
        Residual standard deviation of ``log10 y``.
    """

    exponent: float
    exponent_err: float
    log10_prefactor: float
    log10_prefactor_err: float
    n: int
    scatter: float

    @property
    def prefactor(self) -> float:
        """A (inf when the fit's intercept is beyond float range: see :meth:`predict`)."""
        with np.errstate(over="ignore"):
            return float(np.power(10.0, self.log10_prefactor))

    def predict(self, x):
        """The fitted ``y`` at ``x``, evaluated in log space: a steep fit on a short range
        of x (event durations a few output samples long) has an intercept far beyond float
        range while its values over the data stay moderate, and ``A x**alpha`` overflowed
        (an OverflowError that stopped a report)."""
        x = np.asarray(x, dtype=np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.power(10.0, self.log10_prefactor + self.exponent * np.log10(x))


def fit_power_law(x, y, *, exponent: float | None = None, min_points: int = 3) -> PowerLawFit:
    """Fit ``y = A x**alpha`` by least squares in log-log space.

    Parameters
    ----------
    x, y : array_like of shape (n,)
        Positive values; pairs with a non-positive or NaN member are dropped (an infinite
        one is refused: it is no measurement, and would pull the fit anywhere).
    exponent : float, optional
        Fix the exponent and fit only the prefactor.
    min_points : int, optional
        Fewest usable pairs accepted (at least 3, or 2 with a fixed exponent).

    Returns
    -------
    PowerLawFit
    """
    x, y = as_paired_arrays(x, y)
    ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
    n = int(ok.sum())
    need = max(min_points, 3 if exponent is None else 2)
    if n < need:
        raise ValueError(f"fit_power_law needs at least {need} positive finite pairs; got {n}")
    X, Y = np.log10(x[ok]), np.log10(y[ok])
    xm, ym = X.mean(), Y.mean()
    if exponent is not None:
        alpha = float(exponent)
        intercept = ym - alpha * xm
        s = math.sqrt(float(((Y - intercept - alpha * X) ** 2).sum()) / (n - 1))
        return PowerLawFit(alpha, 0.0, float(intercept), s / math.sqrt(n), n, s)
    sxx = float(((X - xm) ** 2).sum())
    if sxx == 0:
        raise ValueError("fit_power_law needs at least two distinct x values")
    alpha = float(((X - xm) * (Y - ym)).sum()) / sxx
    intercept = ym - alpha * xm
    s = math.sqrt(float(((Y - intercept - alpha * X) ** 2).sum()) / (n - 2))
    return PowerLawFit(
        alpha, s / math.sqrt(sxx), float(intercept), s * math.sqrt(1.0 / n + xm**2 / sxx), n, s
    )


def scaling_relations(
    events, *, exclude_truncated: bool = True, min_points: int = 3
) -> dict[str, PowerLawFit]:
    """Fit the catalogue scaling relations of :data:`SCALING_RELATIONS`.

    Parameters
    ----------
    events : pandas.DataFrame
        A catalogue (columns ``moment``, ``duration``, ``extent``, ``stress_drop`` ...).
    exclude_truncated : bool, optional
        Leave out events that touch the ends of the record or of the fault (their size is
        cut), when a ``truncated`` column exists.
    min_points : int, optional
        Relations with fewer usable events (positive and finite; NaN is dropped) are left
        out of the result, as are those whose events share one x.  An infinite value is
        refused (``ValueError`` naming the column and the row).

    Returns
    -------
    dict
        ``{relation name: PowerLawFit}`` for every relation with enough data.
    """
    events = in_schema_units(events, "scaling_relations")  # (the fits' prefactors are SI)
    rows = events
    if exclude_truncated and "truncated" in events.columns:
        rows = events[~events["truncated"].to_numpy(bool)]
    out = {}
    for name, (xc, yc) in SCALING_RELATIONS.items():
        if xc not in rows.columns or yc not in rows.columns:
            continue
        x, y = rows[xc].to_numpy(float), rows[yc].to_numpy(float)
        for column, values in ((xc, x), (yc, y)):
            bad = np.flatnonzero(np.isinf(values))
            if bad.size:
                raise ValueError(
                    f"scaling_relations: column {column!r} is {float(values[bad[0]])!r} at row "
                    f"{int(bad[0])} ({bad.size} infinite values); expected finite values or NaN"
                )
        try:
            out[name] = fit_power_law(x, y, min_points=min_points)
        except ValueError:
            continue  # too few usable events for this relation, or one x for them all
    return out


def interevent_times(times) -> np.ndarray:
    """Differences of the sorted event times [s] (length n - 1)."""
    t = as_float_array("times", times)
    return np.diff(np.sort(t))


@dataclass(frozen=True)
class GammaFit:
    """Maximum-likelihood gamma law of inter-event times.

    Attributes
    ----------
    shape, shape_err : float
        Shape ``k`` and its standard error (1 for a Poisson process).
    scale, scale_err : float
        Scale ``theta`` [s] and its standard error.
    n : int
        Number of inter-event times.
    mean : float
        Mean inter-event time [s].
    cv : float
        Coefficient of variation (std / mean, ddof=0).
    """

    shape: float
    shape_err: float
    scale: float
    scale_err: float
    n: int
    mean: float
    cv: float


def fit_interevent_gamma(intervals) -> GammaFit:
    """Fit a gamma density to positive inter-event times by maximum likelihood.

    Parameters
    ----------
    intervals : array_like of shape (n,)
        Inter-event times [s], all > 0 (see :func:`interevent_times`).

    Returns
    -------
    GammaFit
    """
    dt = as_float_array("intervals", intervals)
    if dt.size < 3:
        raise ValueError(f"fit_interevent_gamma needs at least 3 intervals; got {dt.size}")
    if (dt <= 0).any():
        raise ValueError(
            f"intervals must be > 0; got {dt[dt <= 0][0]!r} (simultaneous events: merge them)"
        )
    mean = float(dt.mean())
    s = math.log(mean) - float(np.log(dt).mean())
    if s <= 0:
        raise ValueError("all intervals are equal; the gamma shape is unbounded")
    k = (3.0 - s + math.sqrt((s - 3.0) ** 2 + 24.0 * s)) / (12.0 * s)
    for _ in range(100):
        step = (math.log(k) - special.digamma(k) - s) / (1.0 / k - special.polygamma(1, k))
        k_new = k - step
        k = k_new if k_new > 0 else k / 2.0
        if abs(step) <= 1e-15 * k:
            break
    theta = mean / k
    n = dt.size
    info = n * np.array([[special.polygamma(1, k), 1.0 / theta], [1.0 / theta, k / theta**2]])
    cov = np.linalg.inv(info)
    return GammaFit(
        float(k), math.sqrt(cov[0, 0]), float(theta), math.sqrt(cov[1, 1]), n, mean,
        float(dt.std() / mean),
    )  # fmt: skip


def interevent_density(intervals, bins: int = 20) -> tuple[np.ndarray, np.ndarray]:
    """Probability density of inter-event times scaled by their mean, on logarithmic bins.

    Parameters
    ----------
    intervals : array_like of shape (n,)
        Positive inter-event times [s].
    bins : int, optional
        Number of logarithmically spaced bins between the smallest and largest value.

    Returns
    -------
    centres, density : ndarray of shape (bins,)
        Geometric bin centres of ``dt / mean(dt)`` and the density there (integrates to 1
        over the bins).
    """
    dt = as_float_array("intervals", intervals)
    dt = dt[dt > 0]
    if dt.size < 2:
        raise ValueError("interevent_density needs at least 2 positive intervals")
    u = dt / dt.mean()
    edges = np.geomspace(u.min(), u.max() * (1 + 1e-12), int(bins) + 1)
    counts, _ = np.histogram(u, edges)
    return np.sqrt(edges[1:] * edges[:-1]), counts / (u.size * np.diff(edges))
