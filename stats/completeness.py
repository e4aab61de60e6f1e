r"""Completeness magnitude :math:`M_c` of a catalogue of binned magnitudes.

Four estimators, each scanning candidate :math:`m_c` on the magnitude grid (the centres of
bins of width :math:`\delta`) from the smallest upward:

.. math::

    \text{maximum curvature:}\quad M_c = \arg\max_{m_i} N(m_i) + \Delta_{corr}

    \text{KS:}\quad M_c = \min\{m_c : P(D \ge D_{obs} \mid m_c, \hat b) \ge p_{pass}\},\quad
        D = \max_k |F_{emp}(m_k) - F_{GR}(m_k)|,

    F_{GR}(m_c + k\delta) = 1 - e^{-\hat\beta (k+1)\delta}

    \text{b-stability:}\quad M_c = \min\Big\{m_c : \Big|\tfrac1K \textstyle\sum_{k=0}^{K-1}
        b(m_c + k\delta) - b(m_c)\Big| \le \sigma_b(m_c)\Big\},\quad K = \lceil L/\delta \rceil

    \text{goodness of fit:}\quad M_c = \min\{m_c : R(m_c) \ge R_{pass}\},\quad
        R = 1 - \frac{\sum_{i} |B_i - S_i|}{\sum_i B_i}

:math:`N(m_i)` is the count in bin :math:`m_i`; the KS p-value is the fraction of
synthetic Gutenberg–Richter samples of the same size whose distance exceeds the observed
one (drawn exactly as multinomial bin counts; with ``refit=True`` b is re-estimated on each
synthetic sample, the Lilliefors form of the test, which is the correct one when b is
estimated); :math:`B_i, S_i` are the observed and fitted cumulative counts of the bins at or
above :math:`m_c`.  Maximum curvature, KS (without refit) and b-stability follow SeismoStats
(v1.0): the b-stability average includes :math:`b(m_c)` itself, as SeismoStats computes it.

References
----------
Wiemer, S. & Wyss, M. (2000), BSSA 90(4), 859–869 (maximum curvature, goodness of fit).
Woessner, J. & Wiemer, S. (2005), BSSA 95(2), 684–698 (the +0.2 correction, b-stability).
Cao, A. & Gao, S. S. (2002), GRL 29(9), 1334 (b-value stability).
Clauset, A., Shalizi, C. R. & Newman, M. E. J. (2009), SIAM Review 51(4), 661–703 (KS).
Mizrahi, L., Nandan, S. & Wiemer, S. (2021), SRL 92(4), 2333–2342 (KS for Mc).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import stats as sps

from ._validate import as_float_array, as_scalar, check_choice, rng_from
from .gutenberg_richter import LN10, b_value, bin_magnitudes, check_binned, fmd

_TOL = 1e-8


@dataclass(frozen=True)
class McScan:
    """The result of scanning candidate completeness magnitudes.

    Attributes
    ----------
    mc : float
        The completeness magnitude (NaN if no candidate passed).
    b : float
        The b-value at ``mc`` (NaN if none).
    mcs_tested : ndarray of shape (k,)
        Candidates tested, in order.
    b_values : ndarray of shape (k,)
        b at each candidate (NaN where it could not be estimated).
    statistic : ndarray of shape (k,)
        The criterion at each candidate: KS distance, ``|b_avg - b| / sigma_b`` or R.
    p_values : ndarray of shape (k,)
        KS p-values (NaN for the other methods).
    """

    mc: float
    b: float
    mcs_tested: np.ndarray
    b_values: np.ndarray
    statistic: np.ndarray
    p_values: np.ndarray


def mc_maxc(magnitudes, delta_m: float, correction: float = 0.2, *, fmd_bin=None) -> float:
    """Completeness by maximum curvature: the most populated bin plus ``correction``.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Magnitudes (NaN ignored).
    delta_m : float
        Bin width of the magnitudes.
    correction : float, optional
        Added to the modal bin; 0.2 after Woessner & Wiemer (2005).
    fmd_bin : float, optional
        Width of the histogram bins (default ``delta_m``); may be coarser than the binning.
        Coarser bins are centred on multiples of ``fmd_bin`` (as in SeismoStats), not on
        the smallest magnitude, so one event more or less below the mode cannot shift
        every bin and move Mc.

    Returns
    -------
    float
        The completeness magnitude (the lowest modal bin when several tie).
    """
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0, strict=True)
    width = delta_m if fmd_bin is None else as_scalar("fmd_bin", fmd_bin, minimum=0.0, strict=True)
    if math.isclose(width, delta_m, rel_tol=1e-9):
        # the catalogue's own grid, anchored at its smallest magnitude (which lies on it)
        dist = fmd(magnitudes, delta_m)
    else:
        dist = fmd(magnitudes, width, origin=0.0)
    # Rounding drops the float noise of bin + correction (1.4000000000000001).
    return round(float(dist.bins[int(np.argmax(dist.counts))]) + float(correction), 10)


def _candidates(m: np.ndarray, delta_m: float, mcs_test, name: str) -> np.ndarray:
    if mcs_test is not None:
        mcs = np.unique(as_float_array("mcs_test", mcs_test, ndim=None).ravel())
        if mcs.size == 0:
            raise ValueError("mcs_test is empty")
        return mcs
    if delta_m <= 0:
        raise ValueError(f"{name} with delta_m=0 (continuous magnitudes) needs explicit mcs_test")
    lo, hi = m.min(), m.max()
    count = round((hi - lo) / delta_m)
    return bin_magnitudes(lo + delta_m * np.arange(count), delta_m, origin=lo)


def _finite_magnitudes(magnitudes, delta_m):
    m = as_float_array("magnitudes", magnitudes, allow_nan=True, decimal=True)
    m = m[np.isfinite(m)]
    if m.size < 2:
        raise ValueError(f"need at least 2 finite magnitudes; got {m.size}")
    delta_m = as_scalar("delta_m", delta_m, minimum=0.0)
    check_binned(m, delta_m, _TOL)
    return m, delta_m


def ks_test_gr(
    magnitudes,
    mc: float,
    delta_m: float,
    b: float,
    *,
    n_sim: int = 10000,
    refit: bool = False,
    seed=None,
) -> tuple[float, float]:
    """Kolmogorov–Smirnov test of binned magnitudes against a Gutenberg–Richter law.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Binned magnitudes; those below ``mc - delta_m/2`` are ignored.
    mc, delta_m : float
        Lowest bin centre and bin width (``delta_m = 0``: continuous magnitudes).
    b : float
        b-value of the null hypothesis: the law the synthetic samples are drawn from and,
        without ``refit``, the law every distance is measured from.
    n_sim : int, optional
        Number of synthetic samples for the p-value.
    refit : bool, optional
        Lilliefors test: the observed sample's distance and every synthetic sample's are
        measured from the classic b fitted to that sample, so the two are alike whatever
        ``b`` is (a known ``b`` then only sets the synthetic samples' law).  Without it,
        and with ``delta_m = 0``, the p-value is the exact Kolmogorov one.
    seed : int or numpy.random.Generator, optional

    Returns
    -------
    p_value, distance : float
        Fraction of synthetic distances at or above the observed one, and the observed
        distance.
    """
    m = as_float_array("magnitudes", magnitudes, allow_nan=True, decimal=True)
    m = m[np.isfinite(m) & (m >= mc - delta_m / 2 - _TOL)]
    b = as_scalar("b", b, minimum=0.0, strict=True)
    n = m.size
    if n < 2:
        raise ValueError(f"ks_test_gr needs at least 2 magnitudes above mc={mc!r}; got {n}")
    rng = rng_from(seed)
    beta = b * LN10
    if delta_m == 0:
        return _ks_continuous(m - mc, beta, int(n_sim), refit, rng)
    k = np.round((m - mc) / delta_m).astype(np.int64)
    q = math.exp(-beta * delta_m)
    # Enough bins that a synthetic magnitude beyond the last has probability < 1e-3 overall.
    n_bins = max(int(k.max()) + 1, math.ceil(math.log(n * n_sim * 1e3) / (beta * delta_m)))
    kk = np.arange(n_bins)
    observed = np.bincount(k, minlength=n_bins)
    # with refit, the observed sample's own classic fit, as each synthetic sample's below
    q_obs = (k.mean() / (1.0 + k.mean())) if refit else q
    d_obs = float(np.max(np.abs(np.cumsum(observed) / n - (1.0 - q_obs ** (kk + 1)))))
    probs = (1.0 - q) * q**kk
    probs[-1] = q ** (n_bins - 1)  # the tail beyond the last bin is lumped into it
    exceed = 0
    chunk = max(1, int(4e6 // n_bins))
    for start in range(0, int(n_sim), chunk):
        counts = rng.multinomial(n, probs, size=min(chunk, int(n_sim) - start))
        if refit:
            mean_k = counts @ kk / n
            with np.errstate(divide="ignore"):
                q_fit = np.where(mean_k > 0, mean_k / (1.0 + mean_k), 0.0)[:, None]
            theory = 1.0 - q_fit ** (kk + 1)
        else:
            theory = 1.0 - q ** (kk + 1)
        d_sim = np.max(np.abs(np.cumsum(counts, axis=1) / n - theory), axis=1)
        # The tolerance keeps ties (frequent with binned data) from flipping on rounding.
        exceed += int(np.count_nonzero(d_sim >= d_obs - 1e-12))
    return exceed / int(n_sim), d_obs


def _ks_continuous(excess, beta, n_sim, refit, rng):
    n = excess.size

    def distance(x, rate):
        x = np.sort(x, axis=-1)
        cdf = 1.0 - np.exp(-rate * x)
        i = np.arange(1, n + 1)
        return np.maximum(np.max(i / n - cdf, axis=-1), np.max(cdf - (i - 1) / n, axis=-1))

    if not refit:
        d_obs = float(distance(excess, beta))
        return float(sps.kstwo.sf(d_obs, n)), d_obs
    if not excess.mean() > 0:
        raise ValueError(f"all {n} magnitudes equal mc: no b-value to refit")
    d_obs = float(distance(excess, 1.0 / excess.mean()))  # (its own fit, as each sample's)
    exceed = 0
    chunk = max(1, int(2e6 // n))
    for start in range(0, n_sim, chunk):
        sims = rng.exponential(1.0 / beta, size=(min(chunk, n_sim - start), n))
        rates = 1.0 / sims.mean(axis=1, keepdims=True)
        exceed += int(np.count_nonzero(distance(sims, rates) >= d_obs - 1e-12))
    return exceed / n_sim, d_obs


def mc_ks_scan(
    magnitudes,
    delta_m: float,
    mcs_test=None,
    *,
    p_pass: float = 0.1,
    b: float | None = None,
    n_sim: int = 10000,
    refit: bool = False,
    stop_when_passed: bool = True,
    min_events: int = 2,
    seed=None,
) -> McScan:
    """Scan candidate completeness magnitudes with the KS test; see :func:`mc_ks`."""
    m, delta_m = _finite_magnitudes(magnitudes, delta_m)
    mcs = _candidates(m, delta_m, mcs_test, "mc_ks")
    rng = rng_from(seed)
    tested, bs, ds, ps = [], [], [], []
    for mc in mcs:
        sample = m[m >= mc - delta_m / 2 - _TOL]
        b_mc = b
        if b is None:
            try:
                b_mc = b_value(sample, mc, delta_m, min_events=min_events, warn_below=0).b
            except ValueError:
                continue  # too few events or all in the lowest bin: no test possible
        if sample.size < min_events:
            continue
        p, d = ks_test_gr(sample, mc, delta_m, b_mc, n_sim=n_sim, refit=refit, seed=rng)
        tested.append(mc), bs.append(b_mc), ds.append(d), ps.append(p)
        if p >= p_pass and stop_when_passed:
            break
    return _scan_result(tested, bs, ds, ps, passed=np.asarray(ps) >= p_pass)


def mc_ks(magnitudes, delta_m: float, mcs_test=None, **options) -> float:
    """Completeness magnitude: the smallest candidate that passes the KS test.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Binned magnitudes (NaN ignored).
    delta_m : float
        Bin width (0 for continuous magnitudes, then ``mcs_test`` is required).
    mcs_test : array_like, optional
        Candidates; default every bin from the smallest magnitude up.
    **options
        ``p_pass`` (0.1), ``b`` (known b-value; estimated at each candidate by default),
        ``n_sim`` (10000), ``refit`` (False), ``min_events`` (2), ``seed``.

    Returns
    -------
    float
        The completeness magnitude, NaN if no candidate passes.
    """
    return mc_ks_scan(magnitudes, delta_m, mcs_test, **options).mc


def mc_b_stability_scan(
    magnitudes,
    delta_m: float,
    mcs_test=None,
    *,
    stability_range: float = 0.5,
    method: str = "classic",
    stop_when_passed: bool = True,
    min_events: int = 2,
) -> McScan:
    """Scan candidate completeness magnitudes by b-value stability; see :func:`mc_b_stability`."""
    m, delta_m = _finite_magnitudes(magnitudes, delta_m)
    if delta_m <= 0:
        raise ValueError("mc_b_stability needs binned magnitudes (delta_m > 0)")
    check_choice("method", method, ("classic", "utsu"))
    stability_range = as_scalar("stability_range", stability_range, minimum=0.0, strict=True)
    steps = math.ceil(stability_range / delta_m - 1e-9)
    mcs = _candidates(m, delta_m, mcs_test, "mc_b_stability")
    mcs = mcs[mcs + steps * delta_m <= m.max() + _TOL]
    if mcs.size == 0:
        raise ValueError(
            f"the magnitude range {m.min():g}..{m.max():g} is shorter than "
            f"stability_range={stability_range:g} above every candidate"
        )

    def estimate(mc):
        try:
            with warnings.catch_warnings():  # (the criterion is defined on Shi & Bolt's
                warnings.simplefilter("ignore", UserWarning)  # error, coarse bins or not)
                return b_value(m, mc, delta_m, method, min_events=min_events, warn_below=0)
        except ValueError:
            return None

    tested, bs, diffs = [], [], []
    for mc in mcs:
        est = estimate(mc)
        if est is None:
            continue
        above = [estimate(bin_magnitudes(mc + k * delta_m, delta_m, mc)) for k in range(steps)]
        b_avg = math.nan if None in above else sum(e.b for e in above) / steps
        tested.append(mc), bs.append(est.b), diffs.append(abs(b_avg - est.b) / est.std)
        if diffs[-1] <= 1.0 and stop_when_passed:
            break
    return _scan_result(tested, bs, diffs, [math.nan] * len(tested), passed=np.asarray(diffs) <= 1)


def mc_b_stability(magnitudes, delta_m: float, mcs_test=None, **options) -> float:
    """Completeness magnitude: the smallest candidate from which b is stable.

    Stable means that the mean of b over the ``K = ceil(stability_range / delta_m)``
    candidates starting at ``mc`` differs from ``b(mc)`` by at most its Shi & Bolt error.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Binned magnitudes (NaN ignored).
    delta_m : float
        Bin width (> 0).
    mcs_test : array_like, optional
        Candidates; default every bin from the smallest magnitude up to
        ``max(m) - K delta_m``.
    **options
        ``stability_range`` (0.5), ``method`` ("classic" or "utsu"), ``min_events`` (2).

    Returns
    -------
    float
        The completeness magnitude, NaN if no candidate passes.
    """
    return mc_b_stability_scan(magnitudes, delta_m, mcs_test, **options).mc


def mc_gft_scan(
    magnitudes,
    delta_m: float,
    mcs_test=None,
    *,
    level: float = 0.9,
    min_events: int = 2,
    stop_when_passed: bool = True,
) -> McScan:
    """Scan candidate completeness magnitudes by goodness of fit; see :func:`mc_gft`."""
    m, delta_m = _finite_magnitudes(magnitudes, delta_m)
    if delta_m <= 0:
        raise ValueError("mc_gft needs binned magnitudes (delta_m > 0)")
    level = as_scalar("level", level, minimum=0.0)
    mcs = _candidates(m, delta_m, mcs_test, "mc_gft")
    tested, bs, rs = [], [], []
    for mc in mcs:
        try:
            est = b_value(m, mc, delta_m, min_events=min_events, warn_below=0)
        except ValueError:
            continue
        k = np.round((m[m >= mc - delta_m / 2 - _TOL] - mc) / delta_m).astype(np.int64)
        observed = np.cumsum(np.bincount(k)[::-1])[::-1]
        synthetic = k.size * np.exp(-est.beta * delta_m * np.arange(observed.size))
        r = 1.0 - np.abs(observed - synthetic).sum() / observed.sum()
        tested.append(mc), bs.append(est.b), rs.append(r)
        if r >= level and stop_when_passed:
            break
    return _scan_result(tested, bs, rs, [math.nan] * len(tested), passed=np.asarray(rs) >= level)


def mc_gft(magnitudes, delta_m: float, mcs_test=None, **options) -> float:
    """Completeness magnitude by the goodness-of-fit test of Wiemer & Wyss (2000).

    The smallest candidate at which the fitted Gutenberg–Richter law explains the
    cumulative counts of the bins above it to ``level`` (default 0.9, i.e. R = 90 %).

    Returns
    -------
    float
        The completeness magnitude, NaN if no candidate passes.
    """
    return mc_gft_scan(magnitudes, delta_m, mcs_test, **options).mc


def _scan_result(tested, bs, stats, ps, passed) -> McScan:
    tested = np.asarray(tested, dtype=np.float64)
    bs = np.asarray(bs, dtype=np.float64)
    hits = np.flatnonzero(passed) if tested.size else np.array([], dtype=int)
    mc = float(tested[hits[0]]) if hits.size else math.nan
    b = float(bs[hits[0]]) if hits.size else math.nan
    return McScan(mc, b, tested, bs, np.asarray(stats, float), np.asarray(ps, float))
