"""Threshold η0 of nearest-neighbour clustering from the distribution of log10 η.

Reference: Zaliapin & Ben-Zion (2013), J. Geophys. Res. 118, 2847–2864: log10 η of a
clustered catalogue is bimodal, the left mode made of clustered (triggered) events and the
right one of background events.  A two-component Gaussian mixture

.. math::

    p(y) = w_1\\, \\mathcal N(y; \\mu_1, \\sigma_1^2) + w_2\\, \\mathcal N(y; \\mu_2, \\sigma_2^2),
    \\qquad y = \\log_{10} \\eta, \\quad \\mu_1 < \\mu_2,

is fitted by expectation–maximisation (deterministic start: the two halves of the sorted
sample) and log10 η0 is the antimode, the minimum of the mixture density between the means
(``rule="antimode"``, the default: the valley that separates the modes), or the Bayes
boundary where :math:`w_1 \\mathcal N_1 = w_2 \\mathcal N_2` (``rule="bayes"``).  On the
synthetic families of :mod:`labquake.catalog.sequences` the antimode assigns about one per
cent more events correctly: the clustered mode is the heavier and broader one and pulls
the Bayes boundary into the background mode.

The distribution is called bimodal when (i) the mixture beats one Gaussian by the Bayesian
information criterion, (ii) both weights are at least ``min_weight``, (iii) the mixture
density has a dip (a local minimum) between the means and (iv) the Bayes boundary lies
between them.  Otherwise (and for fewer than ``min_links`` values) the fallback is
:math:`\\log_{10}\\eta_0 = \\mu - k\\sigma` of a single Gaussian, ``k = fallback_nsigma``:
the catalogue is read as background and only links markedly closer than its bulk are kept.
The fit is shift-equivariant, so rescaling time or length changes η0 by the same factor
as η and leaves the families unchanged.

Above :data:`EXACT_MAX` values the EM runs on a fine histogram (bins 1/256 of the
narrower component's standard deviation) whose bins keep the count, mean and squared
deviations of their samples: the M-step moments stay exact and only the E-step is
evaluated at bin means, so one iteration costs O(bins) instead of O(n).  On 1e4–1e6
nearest-neighbour values log10 η0 moves by < 1e-6 decades, against a sampling error of
0.03–0.004 decades (``docs/families.md``); 1e6 values take 0.1 s instead of 12 s.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, minimize_scalar
from scipy.stats import norm

EXACT_MAX = 20_000
"""Largest sample fitted exactly by default (about 0.2 s); larger ones are binned."""
BINS_PER_SIGMA = 256
"""Histogram bins per standard deviation of the narrower component in the binned fit."""
MAX_BINS = 2**20
"""Most bins of the binned fit's histogram (empty ones cost nothing)."""


def _start(y):
    """Deterministic start: weights 1/2, moments of the lower and upper half of the sample."""
    n = y.size
    half = n // 2
    ys = np.partition(y, half)  # the half smallest first, as in the sorted sample
    floor = 1e-6 * max(float(np.var(y)), 1e-300)
    mu = np.array([ys[:half].mean(), ys[half:].mean()])
    var = np.array([max(ys[:half].var(), floor), max(ys[half:].var(), floor)])
    return np.array([0.5, 0.5]), mu, var, floor


def _log_components(v, w, mu, var):
    """log(w_k N(v; mu_k, var_k)), shape (len(v), 2)."""
    d = v[:, None] - mu
    return np.log(w) - 0.5 * (d * d / var + np.log(2.0 * np.pi * var))


def _loglik(y, w, mu, var, chunk=1 << 18):
    """Exact log-likelihood of the mixture on every sample (bounded memory)."""
    total = 0.0
    for a in range(0, y.size, chunk):
        logp = _log_components(y[a : a + chunk], w, mu, var)
        total += float(np.logaddexp(logp[:, 0], logp[:, 1]).sum())
    return total


def _em_two_gaussians(y, max_iter=1000, tol=1e-10):
    """EM on the samples themselves (O(n) per iteration)."""
    n = y.size
    w, mu, var, floor = _start(y)
    loglik = -np.inf
    for _ in range(max_iter):
        logp = np.log(w) + norm.logpdf(y[:, None], mu, np.sqrt(var))
        top = logp.max(axis=1, keepdims=True)
        lse = top[:, 0] + np.log(np.exp(logp - top).sum(axis=1))
        resp = np.exp(logp - lse[:, None])
        nk = resp.sum(axis=0)
        if np.any(nk < 1e-12 * n):
            break
        w = nk / n
        mu = (resp * y[:, None]).sum(axis=0) / nk
        var = np.maximum((resp * (y[:, None] - mu) ** 2).sum(axis=0) / nk, floor)
        new = float(lse.sum())
        if abs(new - loglik) <= tol * max(1.0, abs(new)):
            loglik = new
            break
        loglik = new
    logp = np.log(w) + norm.logpdf(y[:, None], mu, np.sqrt(var))
    top = logp.max(axis=1, keepdims=True)
    loglik = float((top[:, 0] + np.log(np.exp(logp - top).sum(axis=1))).sum())
    k = np.argsort(mu)
    return w[k], mu[k], np.sqrt(var[k]), loglik


def _histogram(y, bin_width):
    """Count, sample mean and summed squared deviation from it of every non-empty bin."""
    lo = float(y.min())
    nbins = int(min(np.floor((float(y.max()) - lo) / bin_width), MAX_BINS - 1)) + 1
    idx = np.minimum(((y - lo) / bin_width).astype(np.int64), nbins - 1)
    count = np.bincount(idx, minlength=nbins).astype(np.float64)
    keep = count > 0
    mean = np.zeros(nbins)
    mean[keep] = np.bincount(idx, weights=y, minlength=nbins)[keep] / count[keep]
    dev = np.bincount(idx, weights=(y - mean[idx]) ** 2, minlength=nbins)
    return count[keep], mean[keep], dev[keep]


def _em_binned_once(y, bin_width, max_iter, tol):
    n = y.size
    w, mu, var, floor = _start(y)
    c, ybar, dev = _histogram(y, bin_width)
    loglik = -np.inf
    for _ in range(max_iter):
        logp = _log_components(ybar, w, mu, var)
        lse = np.logaddexp(logp[:, 0], logp[:, 1])
        r = np.exp(logp - lse[:, None])  # responsibility of a bin's samples
        nr = r * c[:, None]
        nk = nr.sum(axis=0)
        if np.any(nk < 1e-12 * n):
            break
        w = nk / n
        mu = (nr * ybar[:, None]).sum(axis=0) / nk
        d = ybar[:, None] - mu
        # sum over a bin's samples of (y - mu)^2 = count (ybar - mu)^2 + dev
        var = np.maximum(((nr * d * d).sum(axis=0) + (r * dev[:, None]).sum(axis=0)) / nk, floor)
        new = float((c * lse).sum())
        if abs(new - loglik) <= tol * max(1.0, abs(new)):
            break
        loglik = new
    k = np.argsort(mu)
    return w[k], mu[k], var[k]


def _em_two_gaussians_binned(y, bins_per_sigma=256, max_iter=1000, tol=1e-10):
    """EM on a fine histogram: O(bins) per iteration instead of O(n).

    Each bin keeps its count, the mean of its samples and their squared deviations from
    that mean, so the M-step moments are those of the samples exactly; only the E-step
    gives every sample of a bin the responsibility of the bin mean, which is within a bin
    width of it.  The bins are 1/``bins_per_sigma`` of the sample's standard deviation,
    made finer (and the fit repeated from the same start) until they are that fine for
    the narrower component too.  The start and the returned log-likelihood are those of
    the samples.
    """
    bin_width = float(np.std(y)) / bins_per_sigma
    for _ in range(4):
        w, mu, var = _em_binned_once(y, bin_width, max_iter, tol)
        narrow = float(np.sqrt(var.min())) / bins_per_sigma
        if bin_width <= 1.5 * narrow or narrow * MAX_BINS < float(np.ptp(y)):
            break
        bin_width = narrow
    return w, mu, np.sqrt(var), _loglik(y, w, mu, var)


def estimate_eta0(
    log_eta,
    *,
    rule: str = "antimode",
    fallback_nsigma: float = 2.0,
    min_weight: float = 0.02,
    min_links: int = 20,
    binned: bool | None = None,
) -> dict:
    """Estimate log10 η0 from nearest-neighbour values.

    Parameters
    ----------
    log_eta : array_like of shape (n,)
        log10 η of the events that have a parent (non-finite values are ignored).
    rule : {"antimode", "bayes"}, default "antimode"
        Where between the two means the threshold goes.
    fallback_nsigma : float, default 2.0
        k of the unimodal fallback ``mu - k sigma``.
    min_weight : float, default 0.02
        Smallest weight of a mixture component for the distribution to count as bimodal.
    min_links : int, default 20
        Fewer finite values than this always use the fallback.
    binned : bool, optional
        Fit the mixture on a histogram with bins 1/256 of the narrower component's
        standard deviation instead of on the samples (:func:`_em_two_gaussians_binned`);
        default: for more than :data:`EXACT_MAX` values.  The threshold moves by less than 1e-3
        decades, far below its sampling error (``docs/families.md``).

    Returns
    -------
    dict
        ``method`` ("mixture" or "fallback"), ``log10_eta0``, ``reason`` (why the
        fallback was used, empty otherwise), and the fitted ``weights``, ``means``,
        ``sigmas``, ``bic_mixture``, ``bic_single``.
    """
    if rule not in ("antimode", "bayes"):
        raise ValueError(f"estimate_eta0: rule={rule!r}; expected 'antimode' or 'bayes'")
    y = np.asarray(log_eta, dtype=np.float64)
    y = y[np.isfinite(y)]
    n = y.size
    out: dict = {"n": int(n), "reason": ""}
    if n == 0:
        out.update(method="fallback", log10_eta0=-np.inf, reason="no links")
        return out
    mu1, s1 = float(y.mean()), float(y.std())
    out["single"] = {"mean": mu1, "sigma": s1}
    fallback = mu1 - float(fallback_nsigma) * s1
    if n < min_links or s1 == 0.0:
        out.update(
            method="fallback",
            log10_eta0=fallback,
            reason=f"only {n} links" if n < min_links else "all log10(eta) equal",
        )
        return out
    if binned is None:
        binned = n > EXACT_MAX
    if binned:
        w, mu, sig, loglik2 = _em_two_gaussians_binned(y, BINS_PER_SIGMA)
    else:
        w, mu, sig, loglik2 = _em_two_gaussians(y)
    out["binned"] = bool(binned)
    loglik1 = float(norm.logpdf(y, mu1, s1).sum())
    bic2 = 5 * np.log(n) - 2 * loglik2
    bic1 = 2 * np.log(n) - 2 * loglik1
    out.update(
        weights=w.tolist(),
        means=mu.tolist(),
        sigmas=sig.tolist(),
        bic_mixture=float(bic2),
        bic_single=float(bic1),
    )

    def density(v):
        return w[0] * norm.pdf(v, mu[0], sig[0]) + w[1] * norm.pdf(v, mu[1], sig[1])

    def log_ratio(v):
        return (np.log(w[0]) + norm.logpdf(v, mu[0], sig[0])) - (
            np.log(w[1]) + norm.logpdf(v, mu[1], sig[1])
        )

    grid = np.linspace(mu[0], mu[1], 2001)
    dens = density(grid)
    reason = ""
    if not bic2 < bic1:
        reason = "one Gaussian fits as well (BIC)"
    elif w.min() < min_weight:
        reason = f"a mixture weight is below min_weight={min_weight}"
    elif not dens[1:-1].min() < min(dens[0], dens[-1]):
        reason = "the mixture density has no dip between the means"
    elif not (log_ratio(mu[0]) > 0.0 > log_ratio(mu[1])):
        reason = "the Bayes boundary is not between the means"
    if reason:
        out.update(method="fallback", log10_eta0=fallback, reason=reason)
        return out
    if rule == "bayes":
        value = brentq(log_ratio, mu[0], mu[1], xtol=1e-12)
    else:
        k = int(np.argmin(dens))
        lo, hi = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
        value = minimize_scalar(
            density, bounds=(lo, hi), method="bounded", options={"xatol": 1e-10}
        ).x
    out.update(method="mixture", rule=rule, log10_eta0=float(value))
    return out
