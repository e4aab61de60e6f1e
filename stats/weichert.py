r"""Weichert (1980): b-value and rate when the completeness magnitude changes with time.

A catalogue is often complete above a high magnitude for a long time and above lower ones
only later (a network that grows, a lab sensor array whose threshold changes).  The
completeness is given as periods: from ``period_start[p]`` until the next start (the last
one until ``end_time``) the catalogue holds every event with :math:`m \ge m_{c,p} - \delta/2`.
Magnitudes are binned to width :math:`\delta` with centres :math:`m_k = m_0 + k\delta`,
:math:`m_0 = \min_p m_{c,p}`.  Bin :math:`k` is observed for the time

.. math::

    T_k = \sum_{p \,:\, m_{c,p} \le m_k} (t_{p+1} - t_p), \qquad t_{P} = t_{end},

and holds :math:`n_k` complete events (an event counts if it is at or above the
completeness of the period it falls in; events before the first period are left out).
For a Gutenberg–Richter rate density :math:`\propto e^{-\beta m}` the events are
multinomial over the bins with probabilities
:math:`p_k = T_k e^{-\beta m_k} / \sum_j T_j e^{-\beta m_j}`, and the maximum-likelihood
:math:`\beta` solves Weichert's equation

.. math::

    \frac{\sum_k T_k\, m_k\, e^{-\beta m_k}}{\sum_k T_k\, e^{-\beta m_k}}
        = \frac{\sum_k n_k m_k}{N}, \qquad N = \sum_k n_k,

with the standard error from the Fisher information,

.. math::

    \sigma_\beta^{-2} = N \left[\frac{\sum_k T_k m_k^2 e^{-\beta m_k}}{\sum_k T_k e^{-\beta m_k}}
        - \left(\frac{\sum_k T_k m_k e^{-\beta m_k}}{\sum_k T_k e^{-\beta m_k}}\right)^{2}
        \right], \qquad b = \beta/\ln 10,\ \sigma_b = \sigma_\beta/\ln 10.

The rate (events per unit time) at or above the lowest bin's lower edge
:math:`m_0 - \delta/2` and its error are

.. math::

    \hat\nu = N\, \frac{\sum_k e^{-\beta m_k}}{\sum_k T_k e^{-\beta m_k}}, \qquad
    \sigma_\nu = \hat\nu / \sqrt N, \qquad
    a = \log_{10}\hat\nu + b\,(m_0 - \delta/2),

``a`` being the :math:`\log_{10}` rate of magnitudes :math:`\ge 0` extrapolated with the
law :math:`N(\ge m) = 10^{a - b m}`.

Which bins the sums run over (``mag_max``, ``empty_bins``):

* ``empty_bins=True`` (Weichert's estimator) with ``mag_max=None``: every bin from
  :math:`m_0` up, an untruncated law; the infinite tail (where :math:`T_k` no longer
  changes) is summed in closed form.  With a single period, or periods that all share one
  :math:`m_c`, this is exactly the classic estimator (Aki 1965; Tinti & Mulargia 1987).
* ``empty_bins=True`` with ``mag_max``: the bins up to ``mag_max`` (the centre of the
  highest bin), a law truncated there, as Weichert (1980) writes it.
* ``empty_bins=False``: only the bins that hold complete events, which is what SeismoStats
  (1.0, ``estimate_b_weichert``) computes, so the same input gives the same numbers there
  (SeismoStats' ``mag_max`` only sets the range of its histogram).

The conventions otherwise follow SeismoStats: ``end_time`` defaults to the last event time,
an event at a period's start belongs to that period, and ``rate_std`` is
:math:`\hat\nu/\sqrt N`.  SeismoStats counts time in calendar years (``datetime64[Y]``)
and takes a table of (lower bin edge, first complete year) rows; here times are numbers in
any unit (seconds for a lab catalogue; the rate is per that unit) and the completeness is
given by period, with bin centres as elsewhere in :mod:`labquake.stats`.  SeismoStats'
table row :math:`(m_e, y)` is the period starting at :math:`y` with
:math:`m_c = m_e + \delta/2`.

References
----------
Weichert, D. H. (1980), "Estimation of the earthquake recurrence parameters for unequal
observation periods for different magnitudes", BSSA 70(4), 1337–1346.
Aki, K. (1965), Bull. Earthquake Res. Inst. 43, 237–239.
Tinti, S. & Mulargia, F. (1987), BSSA 77(6), 2125–2134.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from ._validate import as_float_array, as_scalar
from .gutenberg_richter import LN10, MIN_EVENTS_B, check_binned, warn_few_events


@dataclass(frozen=True)
class WeichertFit:
    """A Weichert (1980) estimate of the Gutenberg–Richter b-value and rate.

    Attributes
    ----------
    b : float
        The b-value.
    std : float
        Its standard error (inverse Fisher information).
    rate : float
        Rate of events at or above ``mc.min() - delta_m/2`` per unit of ``times`` (up to
        ``mag_max + delta_m/2`` for a truncated law; over the occupied bins with
        ``empty_bins=False``).
    rate_std : float
        ``rate / sqrt(n)``.
    a : float
        ``log10(rate) + b * (m0 - delta_m/2)``, ``m0`` the lowest bin summed.
    n : int
        Number of complete events used.
    mc, period_start : tuple of float
        The completeness periods: from ``period_start[p]`` on, complete above ``mc[p]``.
    end_time : float
        End of the last period.
    delta_m : float
        Bin width.
    mag_max : float
        Centre of the highest bin of a truncated law (NaN: untruncated).
    empty_bins : bool
        Whether bins without events were in the sums.
    """

    b: float
    std: float
    rate: float
    rate_std: float
    a: float
    n: int
    mc: tuple[float, ...]
    period_start: tuple[float, ...]
    end_time: float
    delta_m: float
    mag_max: float = math.nan
    empty_bins: bool = True

    @property
    def beta(self) -> float:
        """Rate of the exponential distribution of magnitudes, ``b ln 10``."""
        return self.b * LN10

    @property
    def std_beta(self) -> float:
        """Standard error of ``beta``."""
        return self.std * LN10


def _moments(beta, k, T, tail):
    """``(log S0, S1/S0, S2/S0)`` of the bins ``k`` (bin index, observed for ``T``):
    ``Sj = sum_k T_k k**j exp(-beta k)`` (``beta`` per bin), plus, with ``tail=(K, T_K)``,
    the bins ``K, K+1, ...`` all observed for ``T_K`` (``beta > 0`` then)."""
    lw = np.log(T) - beta * k
    top = float(lw.max()) if k.size else -math.inf
    if tail is not None:
        K, TK = tail
        q = math.exp(-beta)
        r = -math.expm1(-beta)  # 1 - q, accurate when beta is small
        # sum_{k>=K} k^j q^k = q^K (S0, K S0 + S1', K^2 S0 + 2K S1' + S2') with
        # S0 = 1/r, S1' = q/r^2, S2' = q(1+q)/r^3
        lt = math.log(TK) - beta * K - math.log(r)  # log of T_K q^K / r
        top = max(top, lt)
        s1p, s2p = q / r, q * (1.0 + q) / r**2  # S1'/S0, S2'/S0
        tail_terms = (math.exp(lt - top), K + s1p, K * K + 2 * K * s1p + s2p)
    e = np.exp(lw - top)
    s0, s1, s2 = float(e.sum()), float(e @ k), float(e @ (k * k))
    if tail is not None:
        et, t1, t2 = tail_terms
        s0, s1, s2 = s0 + et, s1 + et * t1, s2 + et * t2
    return top + math.log(s0), s1 / s0, s2 / s0


def b_weichert(
    magnitudes,
    times,
    mc,
    period_start,
    delta_m: float,
    *,
    end_time: float | None = None,
    mag_max: float | None = None,
    empty_bins: bool = True,
    binning_tolerance: float = 1e-8,
    warn_below: int = MIN_EVENTS_B,
) -> WeichertFit:
    """Estimate b and the rate with Weichert's (1980) method for time-varying completeness.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Magnitudes binned to ``delta_m`` (any grid offset). NaN entries are ignored.
    times : array_like of shape (n,)
        Event times (any unit, finite; any order).
    mc : float or array_like of shape (P,)
        Completeness magnitude (centre of the lowest complete bin, on the magnitude grid)
        of each period.
    period_start : float or array_like of shape (P,)
        Start time of each period, strictly increasing; a period lasts until the next
        start, the last one until ``end_time``. Events before the first start are ignored.
    delta_m : float
        Bin width, > 0.
    end_time : float, optional
        End of the observation, after every period start and not before any event;
        defaults to the last event time.
    mag_max : float, optional
        Centre of the highest magnitude bin of a law truncated there (on the grid, at or
        above every complete magnitude). Default: untruncated.
    empty_bins : bool, optional
        Sum over every bin in the range (True, Weichert 1980) or only over the bins that
        hold complete events (False, as SeismoStats 1.0).
    binning_tolerance : float, optional
        Largest distance [magnitude units] of a magnitude from its grid point.
    warn_below : int, optional
        Warn (``UserWarning``) when fewer complete events than this give the estimate
        (default :data:`~labquake.stats.MIN_EVENTS_B` = 10, as
        :func:`~labquake.stats.b_value`); 0 never warns.

    Returns
    -------
    WeichertFit
        ``b``, ``std``, ``rate``, ``rate_std``, ``a``, ``n`` and the settings used.

    Raises
    ------
    ValueError
        ``delta_m <= 0``; magnitudes, ``mc`` or ``mag_max`` off the grid; ``mc`` and
        ``period_start`` of different lengths or empty; period starts not strictly
        increasing; ``end_time`` not after the last start or before an event; a complete
        magnitude above ``mag_max``; fewer than 2 complete events; a mean magnitude at the
        end of the range of the summed bins (b unbounded).
    """
    m = as_float_array("magnitudes", magnitudes, allow_nan=True, decimal=True)
    t = as_float_array("times", times)
    if t.shape != m.shape:
        raise ValueError(f"times has shape {t.shape}; expected {m.shape} like magnitudes")
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0, strict=True)
    mcs = as_float_array("mc", np.atleast_1d(mc), decimal=True)
    starts = as_float_array("period_start", np.atleast_1d(period_start))
    if mcs.size == 0 or mcs.shape != starts.shape:
        raise ValueError(
            f"mc and period_start must give one value per completeness period; got "
            f"{mcs.size} and {starts.size}"
        )
    if (np.diff(starts) <= 0).any():
        i = int(np.flatnonzero(np.diff(starts) <= 0)[0])
        raise ValueError(
            f"period_start must be strictly increasing; period_start[{i + 1}]="
            f"{float(starts[i + 1])!r} follows period_start[{i}]={float(starts[i])!r}"
        )
    finite = np.isfinite(m)
    if end_time is None:
        if not finite.any():
            raise ValueError("b_weichert needs at least one finite magnitude")
        end_time = float(t[finite].max())
    end_time = as_scalar("end_time", end_time)
    if not end_time > starts[-1]:
        raise ValueError(
            f"end_time={end_time!r} must be after the last period_start={float(starts[-1])!r}"
        )
    if (t[finite] > end_time).any():
        raise ValueError(f"end_time={end_time!r} is before the event at {float(t[finite].max())!r}")
    for value in mcs:
        check_binned(m, delta_m, binning_tolerance, mc=float(value))
    m0 = float(mcs.min())
    if mag_max is not None:
        mag_max = as_scalar("mag_max", mag_max)
        check_binned(m, delta_m, binning_tolerance, mc=mag_max)
        if mag_max < m0:
            raise ValueError(f"mag_max={mag_max!r} is below the lowest mc={m0!r}")

    # the period of each event; complete if at or above that period's mc
    period = np.searchsorted(starts, t, side="right") - 1
    complete = finite & (period >= 0)
    complete[complete] = m[complete] >= mcs[period[complete]] - delta_m / 2 - binning_tolerance
    k_events = np.round((m[complete] - m0) / delta_m).astype(np.int64)
    n = int(k_events.size)
    if mag_max is not None and n and m[complete].max() > mag_max + delta_m / 2:
        raise ValueError(
            f"the complete magnitude {float(m[complete].max())!r} is above mag_max={mag_max!r}"
        )
    if n < 2:
        raise ValueError(
            f"b_weichert needs at least 2 complete events (at or above the mc of their "
            f"period, after period_start[0]={float(starts[0])!r}); got {n}"
        )

    # observation time of each bin: the periods whose mc is at or below it
    lengths = np.diff(np.append(starts, end_time))
    k_mc = np.round((mcs - m0) / delta_m).astype(np.int64)
    k_top = int(k_mc.max())  # from this bin up every period counts
    counts = np.bincount(k_events)
    if mag_max is not None:
        k_hi = round((mag_max - m0) / delta_m)
    else:
        k_hi = max(k_top, counts.size - 1)
    k_all = np.arange(k_hi + 1)
    T_all = (lengths[None, :] * (k_mc[None, :] <= k_all[:, None])).sum(axis=1)
    tail = None
    if not empty_bins:
        k_sum = np.flatnonzero(counts)
    elif mag_max is None:
        k_sum = np.arange(k_top)  # below the tail
        tail = (k_top, float(lengths.sum()))
    else:
        k_sum = k_all
    T_sum = T_all[k_sum]
    kf = k_sum.astype(np.float64)
    mean_k = float(k_events.mean())

    # Weichert's equation in x = beta * delta_m (per bin): mean_x(beta) = mean_k, decreasing
    def excess(x):
        return _moments(x, kf, T_sum, tail)[1] - mean_k

    lo_k = 0.0 if tail is not None else float(kf.min())
    hi_k = math.inf if tail is not None else float(kf.max())
    if not lo_k < mean_k < hi_k:
        where = "lowest" if mean_k <= lo_k else "highest"
        raise ValueError(
            f"all {n} complete events are in the {where} summed bin: the b-value is "
            "unbounded; lower mc or use more events"
        )
    x0 = math.log1p(1.0 / max(mean_k - lo_k, 1e-300))  # classic estimate, in x
    lo, hi = x0, x0
    if tail is not None:
        while excess(lo) <= 0:
            lo /= 2.0
    else:
        step = 1.0
        while excess(lo) <= 0:
            lo -= step
            step *= 2.0
    step = 1.0
    while excess(hi) >= 0:
        hi += step
        step *= 2.0
    x = optimize.brentq(excess, lo, hi, xtol=1e-300, rtol=4 * np.finfo(float).eps, maxiter=500)
    beta = x / delta_m

    _, mean_x, mean_x2 = _moments(x, kf, T_sum, tail)
    var_m = (mean_x2 - mean_x**2) * delta_m**2
    std_beta = 1.0 / math.sqrt(n * var_m)
    # rate: N sum_k exp(-beta m_k) / sum_k T_k exp(-beta m_k), in logs (shift-free)
    log_den = _moments(x, kf, np.ones_like(T_sum), None if tail is None else (tail[0], 1.0))[0]
    log_num = _moments(x, kf, T_sum, tail)[0]
    rate = n * math.exp(log_den - log_num)
    k_low = int(k_sum.min()) if k_sum.size else 0
    if tail is not None:
        k_low = 0
    b = beta / LN10
    a = math.log10(rate) + b * (m0 + k_low * delta_m - delta_m / 2.0)
    warn_few_events("b_weichert", b, std_beta / LN10, n, "complete events", warn_below)
    return WeichertFit(
        b=b,
        std=std_beta / LN10,
        rate=rate,
        rate_std=rate / math.sqrt(n),
        a=a,
        n=n,
        mc=tuple(float(v) for v in mcs),
        period_start=tuple(float(v) for v in starts),
        end_time=end_time,
        delta_m=delta_m,
        mag_max=math.nan if mag_max is None else mag_max,
        empty_bins=bool(empty_bins),
    )
