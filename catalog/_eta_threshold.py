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
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import brentq, minimize_scalar
from scipy.stats import norm


def _em_two_gaussians(y, max_iter=1000, tol=1e-10):
    n = y.size
    ys = np.sort(y)
    half = n // 2
    mu = np.array([ys[:half].mean(), ys[half:].mean()])
    floor = 1e-6 * max(float(np.var(y)), 1e-300)
    var = np.array([max(ys[:half].var(), floor), max(ys[half:].var(), floor)])
    w = np.array([0.5, 0.5])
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


def estimate_eta0(
    log_eta,
    *,
    rule: str = "antimode",
    fallback_nsigma: float = 2.0,
    min_weight: float = 0.02,
    min_links: int = 20,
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
    w, mu, sig, loglik2 = _em_two_gaussians(y)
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
