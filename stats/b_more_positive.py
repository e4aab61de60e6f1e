r"""The b-more-positive estimator of the Gutenberg–Richter b-value (Lippiello & Petrillo 2024).

b-positive (van der Elst 2021; :func:`labquake.stats.b_value` with ``method="positive"``)
uses the differences of *successive* magnitudes that are positive.  b-more-positive pairs
each event with the first *later* event that is larger by at least :math:`d_{mc}`: with the
complete magnitudes (:math:`m \ge m_c - \delta/2`) in time order :math:`m_1, \dots, m_n`,

.. math::

    j(i) = \min\{\, j > i : m_j - m_i \ge d_{mc} - \delta/2 \,\}, \qquad
    d_i = m_{j(i)} - m_i,

for every :math:`i` that has such a :math:`j` (the other events, the last one among them,
give no difference).  For independent Gutenberg–Richter magnitudes the first later
magnitude above a threshold is itself exponential (geometric in the bin index) above that
threshold, so :math:`d_i - d_{mc}` is Gutenberg–Richter with the same b, whatever
:math:`m_i`.  b is the classic (Aki 1965; Tinti & Mulargia 1987) maximum-likelihood
estimate on the differences, with :math:`m_c \to d_{mc}`:

.. math::

    \hat\beta = \frac{1}{\delta} \ln\!\left(1 + \frac{\delta}{\bar d - d_{mc}}\right)
        \quad(\delta > 0), \qquad
    \hat\beta = \frac{1}{\bar d - d_{mc}} \quad(\delta = 0), \qquad \hat b = \hat\beta/\ln 10,

:math:`\bar d` the (weighted) mean difference.  Short-term incompleteness after a large
event hides small events; a difference needs only its later, *larger*, event to be
detected, which makes the estimator more robust than b-positive, and it keeps more pairs
(an event followed by smaller ones still finds its next larger event).

Several events can share their partner :math:`j`, so the differences are not independent:
the Shi & Bolt (1982) error computed from them as if they were is about half the actual
spread (coverage of ±2σ near 0.7 on independent magnitudes).  The standard error reported
(``BValue.std``, equal to ``BValue.std_bootstrap``) is therefore the bootstrap one, as in
SeismoStats: the events are resampled with replacement, kept in time order, and the whole
estimate (pairing included) is repeated; the standard deviation (ddof = 1) of the finite
b-values is the error.

Conventions (those of SeismoStats 1.0, ``BMorePositiveBValueEstimator``, so that the same
input gives the same b): ``dmc`` defaults to ``delta_m``; the differences are rounded to
the ``delta_m`` grid; a difference carries the weight of its later event :math:`j(i)`; the
bootstrap draws its resamples as ``rng.choice(n, n)`` from ``numpy.random.default_rng(seed)``,
sorts each, and leaves out resamples without a finite b (a seeded bootstrap is SeismoStats'
``_std_bootstrap(n, random_state=seed)`` to rounding).  Two differences: continuous
magnitudes (``delta_m = 0``) are accepted, and a resample whose differences are all in the
lowest bin counts as having no finite b (its mean excess over ``dmc`` is rounding noise,
within ``binning_tolerance``; SeismoStats turns that noise into a b of about 150 and keeps
it).  The search for the partners is vectorised (:func:`next_larger`), O(n log n).

References
----------
Lippiello, E. & Petrillo, G. (2024), "b-more-incomplete and b-more-positive: insights on a
robust estimator of magnitude distribution", JGR Solid Earth 129, e2023JB027849.
van der Elst, N. J. (2021), JGR Solid Earth 126, e2020JB021027.
Aki, K. (1965), Bull. Earthquake Res. Inst. 43, 237–239.
Tinti, S. & Mulargia, F. (1987), BSSA 77(6), 2125–2134.
Shi, Y. & Bolt, B. A. (1982), BSSA 72(5), 1677–1687.
"""

from __future__ import annotations

import math

import numpy as np

from ._validate import as_float_array, as_scalar, rng_from
from .gutenberg_richter import LN10, MIN_EVENTS_B, BValue, check_binned, warn_few_events

METHOD = "more_positive"


def next_larger(magnitudes, threshold) -> np.ndarray:
    """Index of the first later magnitude at or above each event's threshold.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Magnitudes in time order.
    threshold : array_like of shape (n,)
        For event ``i``, the smallest magnitude its partner may have.

    Returns
    -------
    ndarray of int64, shape (n,)
        ``j(i) = min{j > i : magnitudes[j] >= threshold[i]}``, or -1 where there is none.

    Notes
    -----
    Binary lifting on a table of range maxima (``max(m[i:i + 2**k])``): every event skips
    the longest run of later events below its threshold in ``log2(n)`` vectorised steps,
    O(n log n) time and memory.
    """
    m = np.asarray(magnitudes, dtype=np.float64)
    c = np.asarray(threshold, dtype=np.float64)
    n = m.size
    if c.shape != m.shape:
        raise ValueError(f"threshold has shape {c.shape}; expected {m.shape} like magnitudes")
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    # maxima[k][p] = max(m[p : p + 2**k]) for p <= n - 2**k
    maxima = [m]
    while 2 ** len(maxima) <= n:
        prev, half = maxima[-1], 2 ** (len(maxima) - 1)
        maxima.append(np.maximum(prev[:-half], prev[half:]))
    pos = np.arange(1, n + 1, dtype=np.int64)  # the search starts after each event
    for k in range(len(maxima) - 1, -1, -1):
        step = 2**k
        fits = np.flatnonzero(pos + step <= n)
        below = maxima[k][pos[fits]] < c[fits]  # the whole block is below: skip it
        pos[fits[below]] += step
    return np.where(pos < n, pos, -1)


def _more_positive_pairs(m, w, delta_m, dmc):
    """Differences to the next larger event (time-ordered ``m``) and their weights."""
    j = next_larger(m, m + (dmc - delta_m / 2.0))
    i = np.flatnonzero(j >= 0)
    j = j[i]
    diffs = m[j] - m[i]
    if delta_m > 0:
        diffs = np.round(diffs / delta_m) * delta_m
    return diffs, (None if w is None else w[j])


def _classic_b(diffs, w, dmc, delta_m, tol):
    """Classic estimate on the differences: NaN without differences, inf when their mean
    is within ``tol`` of ``dmc`` (every difference in the lowest bin)."""
    if diffs.size == 0 or (w is not None and not w.sum() > 0):
        return math.nan
    excess = float(np.average(diffs, weights=w)) - dmc
    if not excess > tol:
        return math.inf
    beta = math.log1p(delta_m / excess) / delta_m if delta_m > 0 else 1.0 / excess
    return beta / LN10


def b_more_positive(
    magnitudes,
    mc: float,
    delta_m: float,
    *,
    dmc: float | None = None,
    times=None,
    weights=None,
    n_bootstrap: int = 500,
    seed=None,
    min_events: int = 2,
    binning_tolerance: float = 1e-8,
    warn_below: int = MIN_EVENTS_B,
) -> BValue:
    """Estimate the Gutenberg–Richter b-value with b-more-positive (Lippiello & Petrillo 2024).

    Each complete event is paired with the first later event larger by at least ``dmc``
    (``m_j - m_i >= dmc - delta_m/2``) and the classic estimator is applied to those
    differences with ``mc -> dmc``; see the module documentation for the formulas.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Magnitudes, binned to ``delta_m`` (any grid offset), in time order unless ``times``
        is given. NaN entries are ignored.
    mc : float
        Completeness magnitude: the centre of the lowest complete bin. Magnitudes below
        ``mc - delta_m/2`` are left out before the pairing.
    delta_m : float
        Bin width (0 for continuous magnitudes).
    dmc : float, optional
        Smallest magnitude difference of a pair, a multiple of ``delta_m``; defaults to
        ``delta_m`` (to 0 when ``delta_m = 0``).
    times : array_like of shape (n,), optional
        Event times used to order the magnitudes (stable sort: equal times keep their order).
    weights : array_like of shape (n,), optional
        Non-negative frequency weights; a difference carries the weight of its later event.
    n_bootstrap : int, optional
        Number of bootstrap resamples of the events for the standard error (500, as
        SeismoStats; 0: no error, ``std`` is NaN). Each resample keeps the time order and is
        paired anew.
    seed : int or numpy.random.Generator, optional
        Randomness of the bootstrap.
    min_events : int, optional
        Fewest differences accepted; at least 2.
    binning_tolerance : float, optional
        Largest distance [magnitude units] of a magnitude from its grid point.
    warn_below : int, optional
        Warn (``UserWarning``) when the estimate uses fewer differences than this (default
        :data:`~labquake.stats.MIN_EVENTS_B` = 10, as :func:`~labquake.stats.b_value`); 0
        never warns.

    Returns
    -------
    BValue
        ``b``; ``std`` and ``std_bootstrap``, both the bootstrap standard error (NaN when
        ``n_bootstrap=0``; not Shi & Bolt, which is too small for these correlated
        differences); ``n`` (the number of differences); ``method="more_positive"``;
        ``mc`` and ``delta_m``.

    Raises
    ------
    ValueError
        Magnitudes or ``mc`` off the binning grid, negative ``delta_m`` or ``dmc``, ``dmc``
        not a multiple of ``delta_m``, weights or times of another shape than the
        magnitudes, negative weights, fewer than ``min_events`` differences, or all
        differences in the lowest bin (b unbounded).
    """
    m = as_float_array("magnitudes", magnitudes, allow_nan=True, decimal=True)
    mc = as_scalar("mc", mc)
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0)
    dmc = delta_m if dmc is None else as_scalar("dmc", dmc, minimum=0.0)
    if delta_m > 0 and abs(dmc / delta_m - round(dmc / delta_m)) * delta_m > binning_tolerance:
        raise ValueError(f"dmc={dmc!r} must be a multiple of delta_m={delta_m!r}")
    n_bootstrap = int(n_bootstrap)
    if n_bootstrap < 0 or n_bootstrap == 1:
        raise ValueError(f"n_bootstrap must be 0 or at least 2; got {n_bootstrap}")
    min_events = max(2, int(min_events))
    w = None
    if weights is not None:
        w = as_float_array("weights", weights)
        if w.shape != m.shape:
            raise ValueError(f"weights has shape {w.shape}; expected {m.shape} like magnitudes")
        if (w < 0).any():
            raise ValueError(f"weights must be non-negative; got {w[w < 0][0]!r}")
    check_binned(m, delta_m, binning_tolerance, mc=mc)

    keep = np.isfinite(m) & (m >= mc - delta_m / 2.0 - binning_tolerance)
    if times is not None:
        t = as_float_array("times", times)
        if t.shape != m.shape:
            raise ValueError(f"times has shape {t.shape}; expected {m.shape} like magnitudes")
        order = np.flatnonzero(keep)[np.argsort(t[keep], kind="stable")]
    else:
        order = np.flatnonzero(keep)
    mags = m[order]
    wk = None if w is None else w[order]

    diffs, wd = _more_positive_pairs(mags, wk, delta_m, dmc)
    n = int(diffs.size)
    if n < min_events:
        raise ValueError(
            f"b_more_positive needs at least {min_events} pairs with a later event larger by "
            f"dmc - delta_m/2 = {dmc - delta_m / 2:g} among the {mags.size} magnitudes at or "
            f"above mc - delta_m/2 = {mc - delta_m / 2:g}; got {n}"
        )
    total = float(n if wd is None else wd.sum())
    if not total > 0:
        raise ValueError(f"the total weight of the {n} differences is {total}; need more than 0")
    b = _classic_b(diffs, wd, dmc, delta_m, binning_tolerance)
    if not math.isfinite(b):
        raise ValueError(
            f"all {n} differences are in the lowest bin (mean - dmc = "
            f"{float(np.average(diffs, weights=wd)) - dmc:.3g}): the b-value is unbounded; "
            "lower dmc or use more events"
        )
    std = math.nan
    if n_bootstrap:
        std = _bootstrap_std(mags, wk, delta_m, dmc, n_bootstrap, seed, binning_tolerance)
    warn_few_events("b_more_positive", b, std, n, "more-positive magnitude differences",
                    warn_below)  # fmt: skip
    return BValue(b, std, n, METHOD, mc, delta_m, std, std_method="bootstrap")


def _bootstrap_std(mags, w, delta_m, dmc, n_boot, seed, tol) -> float:
    """Standard deviation (ddof=1) of b over resamples of the events, in time order."""
    rng = rng_from(seed)
    n = mags.size
    bs = np.empty(n_boot)
    for r in range(n_boot):
        idx = np.sort(rng.choice(n, size=n, replace=True))
        diffs, wd = _more_positive_pairs(mags[idx], None if w is None else w[idx], delta_m, dmc)
        bs[r] = _classic_b(diffs, wd, dmc, delta_m, tol)
    # A resample with no pair, or every pair in the lowest bin, has no finite b.
    bs = bs[np.isfinite(bs)]
    if bs.size < 2:
        raise ValueError("bootstrap produced fewer than 2 finite b-values; the sample is too small")
    return float(np.std(bs, ddof=1))
