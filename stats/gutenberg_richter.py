r"""Gutenberg–Richter b-value estimators for binned magnitudes.

Above the completeness magnitude :math:`m_c` magnitudes are exponentially distributed,
:math:`N(\ge m) \propto 10^{-b (m - m_c)}`, with :math:`\beta = b \ln 10`.  Magnitudes come
binned to a grid of width :math:`\delta` (``delta_m``) whose lowest complete bin is centred on
:math:`m_c`; only magnitudes :math:`m \ge m_c - \delta/2` are used.  With
:math:`\bar m` the (weighted) mean of the magnitudes used:

.. math::

    \text{classic (Aki 1965; Tinti \& Mulargia 1987):}\quad
        \hat\beta = \frac{1}{\delta} \ln\!\left(1 + \frac{\delta}{\bar m - m_c}\right)
        \quad(\delta > 0), \qquad \hat\beta = \frac{1}{\bar m - m_c} \quad(\delta = 0)

    \text{utsu (Utsu 1965):}\quad \hat\beta = \frac{1}{\bar m - m_c + \delta/2}

    \text{positive (van der Elst 2021):}\quad \text{classic applied to the differences }
        d_i = m_{i+1} - m_i \ge d_{mc} - \delta/2 \text{ with } m_c \to d_{mc}

The classic estimator is the exact maximum-likelihood estimator for binned magnitudes:
binned exponential magnitudes are geometric in the bin index.  The standard error is by
default that of Shi & Bolt (1982),

.. math::

    \sigma_b = \ln 10 \; \hat b^2 \; \frac{s_m}{\sqrt{n - 1}}, \qquad
    s_m^2 = \frac{\sum w_i (m_i - \bar m)^2}{\sum w_i},

with :math:`n = \sum w_i` (the number of events without weights); for b-positive the
:math:`m_i` are the retained differences.  These definitions, the filtering and the
handling of ``dmc`` and weights follow SeismoStats (v1.0), so the same input gives the same
numbers.

Shi & Bolt treat the magnitudes as continuous.  Binned, the classic estimate's asymptotic
error is that of the geometric law's maximum-likelihood estimate (``std_method="binned"``,
the error :func:`~labquake.stats.b_weichert` gives on one period),

.. math::

    \sigma_b = \frac{1 - q}{\ln 10 \; \delta \sqrt{n q}}, \qquad q = 10^{-\hat b \delta},

which Shi & Bolt's underestimates by the factor :math:`(\beta\delta)^2 q / (1 - q)^2`:
under 1 % at :math:`b = 1, \delta = 0.1`, 11 % at :math:`b = 1, \delta = 0.5`, 21 % at
:math:`b = 1.5, \delta = 0.5`.  :func:`b_value` warns where that factor is below 0.9
(:func:`shi_bolt_ratio`).

References
----------
Aki, K. (1965), Bull. Earthquake Res. Inst. 43, 237–239.
Utsu, T. (1965), Geophys. Bull. Hokkaido Univ. 13, 99–103.
Tinti, S. & Mulargia, F. (1987), BSSA 77(6), 2125–2134.
Shi, Y. & Bolt, B. A. (1982), BSSA 72(5), 1677–1687.
van der Elst, N. J. (2021), JGR Solid Earth 126, e2020JB021027.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from ._validate import as_float_array, as_scalar, check_choice, rng_from

METHODS = ("classic", "utsu", "positive")
STD_METHODS = ("shi_bolt", "binned")  # b_value(std_method=...)
# b_value warns where Shi & Bolt's error is below the binned law's by more than this factor
SHI_BOLT_WARN = 0.9
LN10 = math.log(10.0)
# fewer events than this give a b-value that is noise: its standard error b/sqrt(n) is 0.3
# at n = 10 (b_value warns; labquake.stats.catalogue_b_value gives none)
MIN_EVENTS_B = 10


def warn_few_events(function: str, b: float, std: float, n: int, what: str,
                    warn_below: int, stacklevel: int = 3) -> None:  # fmt: skip
    """The ``UserWarning`` of a b-value estimated from fewer than ``warn_below`` (default
    :data:`MIN_EVENTS_B`) magnitudes, differences or events ``what``: one rule for every
    estimator.  ``stacklevel`` 3 points at the caller of the estimator that calls this."""
    if n >= warn_below:
        return
    error = f" ± {std:.2g}" if math.isfinite(std) else ""
    warnings.warn(
        f"{function}: b = {b:.3g}{error} from n = {n} {what}, fewer than {warn_below}: "
        "its error is of the order of b itself, it says little about the catalogue",
        UserWarning,
        stacklevel=stacklevel,
    )


@dataclass(frozen=True)
class BValue:
    """A b-value estimate.

    Attributes
    ----------
    b : float
        The b-value.
    std : float
        Standard error of ``b``: Shi & Bolt's (1982), or the binned law's (``std_method``);
        for ``"more_positive"`` the bootstrap error (its differences share partners, so
        Shi & Bolt underestimates the spread: :func:`~labquake.stats.b_more_positive`).
    n : int
        Number of magnitudes (for ``"positive"`` and ``"more_positive"``: of differences)
        used.
    method : str
        ``"classic"``, ``"utsu"``, ``"positive"`` or ``"more_positive"``.
    mc, delta_m : float
        Completeness magnitude (centre of the lowest bin) and bin width used.
    std_bootstrap : float
        Bootstrap standard error (NaN unless requested with ``n_bootstrap``).
    std_method : str
        How ``std`` was found: ``"shi_bolt"``, ``"binned"`` or ``"bootstrap"``.
    """

    b: float
    std: float
    n: int
    method: str = "classic"
    mc: float = math.nan
    delta_m: float = math.nan
    std_bootstrap: float = math.nan
    std_method: str = "shi_bolt"

    @property
    def beta(self) -> float:
        """Rate of the exponential distribution of magnitudes, ``b ln 10``."""
        return self.b * LN10


def check_binned(magnitudes: np.ndarray, delta_m: float, tolerance: float = 1e-8, *, mc=None):
    """Raise ValueError unless the magnitudes (and ``mc``) lie on one grid of width ``delta_m``.

    The grid is anchored at the smallest magnitude, so any offset (0.05 on a 0.1 grid) is
    accepted; ``mc`` must lie on the same grid, since it is the centre of the lowest bin.
    ``tolerance`` is in magnitude units.
    """
    m = magnitudes[np.isfinite(magnitudes)]
    if delta_m <= 0 or m.size == 0:
        return
    origin = float(m.min())
    offset = (m - origin) / delta_m
    bad = np.abs(offset - np.round(offset)) * delta_m > tolerance
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"magnitudes are not binned to delta_m={delta_m!r}: magnitude {m[i]!r} is not on "
            f"the grid {origin!r} + k*{delta_m!r} (tolerance {tolerance}); bin them first "
            "(labquake.stats.bin_magnitudes) or pass delta_m=0 for continuous magnitudes"
        )
    if mc is not None:
        k = (mc - origin) / delta_m
        if abs(k - round(k)) * delta_m > tolerance:
            raise ValueError(
                f"mc={mc!r} is not on the magnitude grid {origin!r} + k*{delta_m!r}; mc must be "
                "the centre of the lowest complete bin"
            )


def bin_magnitudes(magnitudes, delta_m: float, origin: float = 0.0):
    """Round magnitudes to the nearest bin centre ``origin + k * delta_m`` (halves round up).

    Returns an array of the shape of ``magnitudes`` (a float for a scalar).
    """
    m = as_float_array("magnitudes", magnitudes, ndim=None, allow_nan=True, decimal=True)
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0, strict=True)
    k = np.floor((m - origin) / delta_m + 0.5 + 1e-9)
    # Rounding to a decimal count removes the float noise of k*delta_m (0.30000000000000004).
    decimals = max(0, -math.floor(math.log10(delta_m)) + 6)
    binned = np.round(origin + k * delta_m, decimals)
    return float(binned) if binned.ndim == 0 else binned


def _mean_and_spread(m: np.ndarray, w: np.ndarray | None) -> tuple[float, float, float]:
    """Weighted mean, weighted population standard deviation and total weight."""
    if w is not None and not w.sum() > 0:
        raise ValueError(
            f"the weights of the {m.size} magnitudes (or differences) used sum to "
            f"{float(w.sum())!r}; expected a positive total weight"
        )
    mean = float(np.average(m, weights=w))
    spread = math.sqrt(float(np.average((m - mean) ** 2, weights=w)))
    total = float(m.size if w is None else w.sum())
    return mean, spread, total


def _beta_from_mean(excess, delta_m: float, method: str):
    """beta from the mean excess over mc (``mean(m) - mc``); works on arrays too."""
    if method == "utsu":
        return 1.0 / (excess + delta_m / 2.0)
    if delta_m > 0:
        return np.log1p(delta_m / excess) / delta_m
    return 1.0 / excess


def shi_bolt_std(magnitudes, b: float, weights=None) -> float:
    """Shi & Bolt (1982) standard error of a b-value estimated from ``magnitudes``.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        The magnitudes actually used by the estimator (for b-positive, the differences).
    b : float
        The estimated b-value.
    weights : array_like of shape (n,), optional
        Frequency weights; the effective number of events is their sum.
    """
    m = as_float_array("magnitudes", magnitudes, decimal=True)
    w = None if weights is None else as_float_array("weights", weights)
    _, spread, total = _mean_and_spread(m, w)
    if total <= 1:
        raise ValueError(f"shi_bolt_std needs more than one event (total weight {total})")
    return LN10 * b**2 * spread / math.sqrt(total - 1.0)


def b_value(
    magnitudes,
    mc: float,
    delta_m: float,
    method: str = "classic",
    *,
    dmc: float | None = None,
    times=None,
    weights=None,
    n_bootstrap: int = 0,
    seed=None,
    min_events: int = 2,
    binning_tolerance: float = 1e-8,
    warn_below: int = MIN_EVENTS_B,
    std_method: str = "shi_bolt",
) -> BValue:
    """Estimate the Gutenberg–Richter b-value of binned magnitudes.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Magnitudes, binned to ``delta_m`` (any grid offset). NaN entries are ignored.
        For ``"positive"`` they must be in time order unless ``times`` is given.
    mc : float
        Completeness magnitude: the centre of the lowest complete bin. Magnitudes below
        ``mc - delta_m/2`` are ignored.
    delta_m : float
        Bin width (0 for continuous magnitudes).
    method : {"classic", "utsu", "positive"}
        Estimator; see the module documentation for the formulas.
    dmc : float, optional
        ``"positive"`` only: smallest magnitude difference kept (differences below
        ``dmc - delta_m/2`` are dropped); defaults to ``delta_m``.
    times : array_like of shape (n,), optional
        ``"positive"`` only: event times used to order the magnitudes.
    weights : array_like of shape (n,), optional
        Non-negative frequency weights (for ``"positive"`` a difference carries the weight
        of its second event).
    n_bootstrap : int, optional
        Number of bootstrap resamples of the used sample for ``std_bootstrap`` (0: none).
    seed : int or numpy.random.Generator, optional
        Randomness of the bootstrap.
    min_events : int, optional
        Fewest magnitudes (differences) accepted; at least 2.
    binning_tolerance : float, optional
        Largest distance [magnitude units] of a magnitude from its grid point.
    warn_below : int, optional
        Warn (``UserWarning``) when the estimate uses fewer magnitudes (differences) than
        this (default :data:`MIN_EVENTS_B` = 10: a b-value of fewer events is noise); 0
        never warns.
    std_method : {"shi_bolt", "binned"}
        The standard error: Shi & Bolt's (SeismoStats' convention; it treats the
        magnitudes as continuous), or the asymptotic error of the maximum-likelihood
        estimate of binned magnitudes (``"classic"`` and ``"positive"`` only; Aki's
        ``b / sqrt(n)`` for ``delta_m = 0``).  With ``"shi_bolt"`` a ``UserWarning`` says
        when the bins are coarse enough that it is more than 10 % below the binned one.

    Returns
    -------
    BValue
        ``b``, ``std``, ``n`` and the settings used.

    Raises
    ------
    ValueError
        Unknown method, magnitudes or ``mc`` off the binning grid, fewer than
        ``min_events`` usable events, or all events in the lowest bin (b unbounded, for
        every method: Utsu's finite value there, ``2 / (delta_m ln 10)``, is the bin
        width's, not the catalogue's).
    """
    method = check_choice("method", method, METHODS)
    std_method = check_choice("std_method", std_method, STD_METHODS)
    if std_method == "binned" and method == "utsu":
        raise ValueError(
            "std_method='binned' is the error of the maximum-likelihood estimates "
            "(method 'classic' or 'positive'); Utsu's approximation takes 'shi_bolt'"
        )
    m = as_float_array("magnitudes", magnitudes, allow_nan=True, decimal=True)
    mc = as_scalar("mc", mc)
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0)
    min_events = max(2, int(min_events))
    w = None
    if weights is not None:
        w = as_float_array("weights", weights)
        if w.shape != m.shape:
            raise ValueError(f"weights has shape {w.shape}; expected {m.shape} like magnitudes")
        if (w < 0).any():
            raise ValueError(f"weights must be non-negative; got {w[w < 0][0]!r}")
    if method != "positive":
        if dmc is not None or times is not None:
            raise ValueError(f"dmc and times are only used by method='positive'; got {method!r}")
    check_binned(m, delta_m, binning_tolerance, mc=mc)

    keep = np.isfinite(m) & (m >= mc - delta_m / 2.0 - binning_tolerance)
    if method == "positive":
        sample, w, d_mc = _positive_differences(m, keep, w, times, delta_m, dmc, binning_tolerance)
    else:
        sample, w, d_mc = m[keep], (None if w is None else w[keep]), mc
    n = int(sample.size)
    what = "positive magnitude differences" if method == "positive" else "magnitudes"
    if n < min_events:
        raise ValueError(
            f"b_value(method={method!r}) needs at least {min_events} {what} at or above "
            f"{'dmc' if method == 'positive' else 'mc'} - delta_m/2 = {d_mc - delta_m / 2:g}; "
            f"got {n}"
        )
    mean, _, total = _mean_and_spread(sample, w)
    excess = mean - d_mc
    if not excess > binning_tolerance:
        ref = "dmc" if method == "positive" else "mc"
        raise ValueError(
            f"all {n} {what} are in the lowest bin (mean - {ref} = {excess:.3g}): the b-value "
            "is unbounded; lower mc or use more events"
        )
    if total <= 1:
        raise ValueError(f"the total weight of the {n} {what} is {total}; need more than 1")
    b = float(_beta_from_mean(excess, delta_m, method)) / LN10
    std = shi_bolt_std(sample, b, w)
    if method != "utsu":
        if std_method == "binned":
            std = binned_std(b, delta_m, total)
        elif delta_m > 0 and (ratio := shi_bolt_ratio(b, delta_m)) < SHI_BOLT_WARN:
            warnings.warn(
                f"b_value: at b = {b:.3g} and delta_m = {delta_m:g} Shi & Bolt's error (the "
                f"default std, for continuous magnitudes) is {1 - ratio:.0%} below the binned "
                "law's; std_method='binned' gives the latter",
                UserWarning,
                stacklevel=2,
            )
    warn_few_events("b_value", b, std, n, what, warn_below)
    std_boot = math.nan
    if n_bootstrap:
        std_boot = _bootstrap_std(sample, w, d_mc, delta_m, method, int(n_bootstrap), seed)
    return BValue(b, std, n, method, mc, delta_m, std_boot, std_method)


def shi_bolt_ratio(b: float, delta_m: float) -> float:
    """Shi & Bolt's standard error over the binned law's (:func:`binned_std`) for a
    Gutenberg–Richter sample of b-value ``b`` binned to ``delta_m``, in the limit of many
    events: :math:`(\\beta\\delta)^2 q / (1 - q)^2`, 1 for ``delta_m = 0``."""
    x = b * LN10 * delta_m
    if x == 0:
        return 1.0
    return x * x * math.exp(-x) / math.expm1(-x) ** 2


def binned_std(b: float, delta_m: float, n: float) -> float:
    """Asymptotic standard error of the maximum-likelihood b-value of ``n`` magnitudes
    binned to ``delta_m`` (geometric bin indices, :math:`q = 10^{-b\\delta}`):
    :math:`(1 - q) / (\\ln 10 \\, \\delta \\sqrt{n q})`, and Aki's :math:`b / \\sqrt n`
    for ``delta_m = 0``, its limit.  ``n`` may be a total weight."""
    if n <= 0:
        raise ValueError(f"binned_std needs a positive number of events; got {n}")
    if delta_m == 0:
        return b / math.sqrt(n)
    q = math.exp(-b * LN10 * delta_m)
    return -math.expm1(-b * LN10 * delta_m) / (LN10 * delta_m * math.sqrt(n * q))


def _positive_differences(m, keep, w, times, delta_m, dmc, tol):
    """Differences of successive complete magnitudes (time order), those >= dmc - delta_m/2."""
    dmc = delta_m if dmc is None else as_scalar("dmc", dmc, minimum=0.0)
    if delta_m > 0 and abs(dmc / delta_m - round(dmc / delta_m)) * delta_m > tol:
        raise ValueError(f"dmc={dmc!r} must be a multiple of delta_m={delta_m!r}")
    mags = m[keep]
    wk = None if w is None else w[keep]
    if times is not None:
        t = as_float_array("times", times)
        if t.shape != m.shape:
            raise ValueError(f"times has shape {t.shape}; expected {m.shape} like magnitudes")
        order = np.argsort(t[keep], kind="stable")
        mags = mags[order]
        wk = None if wk is None else wk[order]
    diffs = np.diff(mags)
    larger = diffs >= dmc - delta_m / 2.0
    if delta_m > 0:
        diffs = np.round(diffs / delta_m) * delta_m
    return diffs[larger], (None if wk is None else wk[1:][larger]), dmc


def _bootstrap_std(sample, w, d_mc, delta_m, method, n_boot, seed) -> float:
    """Standard deviation (ddof=1) of b over bootstrap resamples of the used sample."""
    rng = rng_from(seed)
    n = sample.size
    idx = rng.integers(0, n, size=(n_boot, n))
    if w is None:
        means = sample[idx].mean(axis=1)
    else:
        ww = w[idx]
        with np.errstate(invalid="ignore", divide="ignore"):
            means = (ww * sample[idx]).sum(axis=1) / ww.sum(axis=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        bs = _beta_from_mean(means - d_mc, delta_m, method) / LN10
    # A resample with every event in the lowest bin has no finite b; it carries no spread.
    bs = bs[np.isfinite(bs)]
    if bs.size < 2:
        raise ValueError("bootstrap produced fewer than 2 finite b-values; the sample is too small")
    return float(np.std(bs, ddof=1))


@dataclass(frozen=True)
class FMD:
    """Frequency–magnitude distribution on bin centres.

    Attributes
    ----------
    bins : ndarray of shape (k,)
        Bin centres, from the smallest to the largest magnitude.
    counts : ndarray of shape (k,)
        Events per bin (incremental).
    cumulative : ndarray of shape (k,)
        Events in the bin or above.
    """

    bins: np.ndarray
    counts: np.ndarray
    cumulative: np.ndarray


def fmd(magnitudes, delta_m: float, weights=None, *, origin=None) -> FMD:
    """Frequency–magnitude distribution of magnitudes on bins of width ``delta_m``.

    Magnitudes are rounded to the nearest centre ``origin + k delta_m`` (halves round up).
    By default the grid is anchored at the smallest magnitude, which for a catalogue binned
    to ``delta_m`` is its own grid.  For bins coarser than the catalogue's binning give
    ``origin=0.0``: bins centred on multiples of ``delta_m`` (as SeismoStats' ``get_fmd``)
    do not move when an event below the others is added or removed.  NaN magnitudes are
    ignored.
    """
    m = as_float_array("magnitudes", magnitudes, allow_nan=True, decimal=True)
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0, strict=True)
    w = None if weights is None else as_float_array("weights", weights)
    if w is not None and w.shape != m.shape:
        raise ValueError(f"fmd: weights has {w.size} values for {m.size} magnitudes; expected "
                         "one weight per magnitude")  # fmt: skip
    keep = np.isfinite(m)
    m = m[keep]
    if w is not None:
        w = w[keep]
    if m.size == 0:
        raise ValueError("fmd needs at least one finite magnitude")
    origin = float(m.min()) if origin is None else as_scalar("origin", origin)
    k = np.floor((m - origin) / delta_m + 0.5 + 1e-9).astype(np.int64)
    first = int(k.min())
    counts = np.bincount(k - first, weights=w)
    bins = bin_magnitudes(origin + delta_m * (first + np.arange(counts.size)), delta_m, origin)
    if w is None:
        counts = counts.astype(np.int64)
    return FMD(bins, counts, np.cumsum(counts[::-1])[::-1])


def simulate_magnitudes(n: int, b: float, mc: float, delta_m: float, seed=None) -> np.ndarray:
    """Draw ``n`` Gutenberg–Richter magnitudes binned to ``delta_m`` with lowest bin at ``mc``.

    Continuous magnitudes are exponential with rate ``b ln 10`` above ``mc - delta_m/2`` and
    are rounded to the bin centres ``mc + k delta_m``: the bin index is then geometric, the
    model for which the classic estimator is the exact maximum-likelihood estimator.
    ``delta_m = 0`` returns the continuous magnitudes above ``mc``.
    """
    b = as_scalar("b", b, minimum=0.0, strict=True)
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0)
    rng = rng_from(seed)
    continuous = rng.exponential(1.0 / (b * LN10), size=int(n))
    if delta_m == 0:
        return mc + continuous
    return bin_magnitudes(mc - delta_m / 2.0 + continuous, delta_m, origin=mc)
