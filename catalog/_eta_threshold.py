"""Threshold η0 of nearest-neighbour clustering from the distribution of log10 η.

The default (:func:`estimate_eta0_auto`, ``threshold_method="auto"``) uses the 1-D mixture
below when its modes are clearly separated; otherwise, if the links are closer than in
time-randomized copies of the catalogue (:func:`randomization_test`; Zaliapin & Ben-Zion
2020, J. Geophys. Res. 125, e2018JB017120), a 2-D Gaussian mixture in
(log10 T, log10 R) (:func:`estimate_eta0_2d`; Zaliapin & Ben-Zion 2013) with as many
links below η0 as it assigns to the clustered mode; else the fallback.  With map
distances (``rule2d="expected-f1"``) every clustered catalogue, a clear 1-D dip
included, takes the 2-D mixture, and η0 maximises the F1 expected under its posteriors
(:func:`expected_f1_threshold`).  The rest of this
docstring is the 1-D mixture (``threshold_method="mixture1d"``).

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
    k = float(fallback_nsigma)
    if not (np.isfinite(k) and k >= 0.0):
        raise ValueError(f"estimate_eta0: fallback_nsigma={fallback_nsigma!r}; expected k >= "
                         "0 (the fallback threshold is k standard deviations below the "
                         "mean)")  # fmt: skip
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


# ---------------------------------------------------------------------------------------
# Default threshold ("auto"): 1-D antimode when the modes are clearly separated, else a
# 2-D Gaussian mixture in (log10 T, log10 R), gated by time-randomized copies.
# ---------------------------------------------------------------------------------------

THRESHOLD_METHODS = ("auto", "mixture1d", "mixture2d")
"""``threshold_method`` of :func:`labquake.catalog.cluster_events` (``"auto"`` the default)."""
DIP_MAX = 0.6
"""A 1-D mixture counts as clearly bimodal when its density minimum between the means is at
most this fraction of the lower of the densities at the two means."""
RANDOM_QUANTILE = 0.1
"""Quantile of the time-randomized log10 η below which the observed links are counted."""
Z_MIN = 4.0
"""Smallest excess (in standard deviations of the randomized copies) that counts as
clustering."""
N_RANDOM_MAX = 9
"""Most time-randomized copies (fewer above 2e4 events, at least 2)."""
RANDOM_SEED = 0
"""Seed of the randomized event times (the result is deterministic)."""


def dip_ratio(fit: dict) -> float:
    """Density minimum of a fitted 1-D mixture between its means over the lower of the two
    densities at the means (1 when there is no dip; NaN without a mixture fit)."""
    if "weights" not in fit:
        return float("nan")
    w, mu, sig = (np.asarray(fit[k], dtype=np.float64) for k in ("weights", "means", "sigmas"))
    grid = np.linspace(mu[0], mu[1], 2001)
    dens = w[0] * norm.pdf(grid, mu[0], sig[0]) + w[1] * norm.pdf(grid, mu[1], sig[1])
    return float(dens.min() / min(dens[0], dens[-1]))


def _log_gauss_2d(X, w, mu, cov):
    """log(w N(X; mu, cov)) of one 2-D component (closed-form 2x2 inverse)."""
    a, b, d = cov[0, 0], cov[0, 1], cov[1, 1]
    det = a * d - b * b
    dx, dy = X[:, 0] - mu[0], X[:, 1] - mu[1]
    quad = (d * dx * dx - 2.0 * b * dx * dy + a * dy * dy) / det
    return np.log(w) - 0.5 * (quad + np.log(det)) - np.log(2.0 * np.pi)


def em_two_gaussians_2d(X, max_iter: int = 1000, tol: float = 1e-10):
    """Two-component Gaussian mixture with full covariances, fitted by EM.

    Deterministic start: the links below and above the median of ``X[:, 0] + X[:, 1]``
    (log10 η) as the two components.  Each covariance gets a floor of 1e-6 of the
    sample's mean variance on its diagonal (a distance floor ``r_min`` puts many links on
    a line in the plane).  Components are returned in increasing order of
    ``mu[0] + mu[1]`` (the clustered one first).

    Returns
    -------
    weights (2,), means (2, 2), covariances (2, 2, 2), responsibilities (n, 2),
    log-likelihood, and whether a component collapsed (then the others are the last
    iterate).
    """
    X = np.asarray(X, dtype=np.float64)
    n = X.shape[0]
    y = X[:, 0] + X[:, 1]
    lower = y <= np.median(y)
    resp = np.c_[lower, ~lower].astype(np.float64)
    floor = 1e-6 * max(float(np.trace(np.cov(X.T, bias=True))) / 2.0, 1e-300)
    w = np.array([0.5, 0.5])
    mu = np.zeros((2, 2))
    cov = np.tile(np.eye(2), (2, 1, 1))
    loglik = -np.inf
    collapsed = False
    for _ in range(max_iter):
        nk = resp.sum(axis=0)
        if np.any(nk < 1e-9 * n):
            collapsed = True
            break
        w = nk / n
        mu = (resp.T @ X) / nk[:, None]
        for k in range(2):
            d = X - mu[k]
            cov[k] = (resp[:, k, None] * d).T @ d / nk[k] + floor * np.eye(2)
        logp = np.c_[_log_gauss_2d(X, w[0], mu[0], cov[0]), _log_gauss_2d(X, w[1], mu[1], cov[1])]
        lse = np.logaddexp(logp[:, 0], logp[:, 1])
        resp = np.exp(logp - lse[:, None])
        new = float(lse.sum())
        if abs(new - loglik) <= tol * max(1.0, abs(new)):
            loglik = new
            break
        loglik = new
    k = np.argsort(mu.sum(axis=1), kind="stable")
    return w[k], mu[k], cov[k], resp[:, k], loglik, collapsed


def count_threshold(log_eta, fraction: float) -> float:
    """log10 η0 with ``round(fraction * n)`` of the values strictly below it: the midpoint
    between that order statistic and the next (so rounding of η cannot move a link)."""
    ys = np.sort(np.asarray(log_eta, dtype=np.float64))
    n = ys.size
    k = int(np.clip(np.round(fraction * n), 0, n))
    if k == 0:
        return float(ys[0])
    if k == n:
        return float(ys[-1] + 1.0)
    return float(0.5 * (ys[k - 1] + ys[k]))


RULES_2D = ("count", "expected-f1")
"""How :func:`estimate_eta0_2d` places η0 from the 2-D mixture."""


def expected_f1_threshold(log_eta, p_clustered) -> tuple[float, float, int]:
    """log10 η0 that maximises the F1 of "triggered" expected under the posteriors.

    With the links in increasing order of η and p_i the posterior probability that link i
    belongs to the clustered component, keeping the k closest has the expected F1
    (ratio of the expectations) ``2 Σ_{i<=k} p_i / (k + Σ_i p_i)``; k is the best of
    these over the cuts between distinct η values (k = 0 included), and log10 η0 the
    midpoint between the k-th and the next value.  Returns ``(log10_eta0,
    expected_f1, k)``.
    """
    y = np.asarray(log_eta, dtype=np.float64)
    p = np.asarray(p_clustered, dtype=np.float64)
    order = np.argsort(y, kind="stable")
    ys, ps = y[order], p[order]
    n = ys.size
    if n == 0:
        return -np.inf, 0.0, 0
    k = np.arange(1, n + 1)
    ef1 = 2.0 * np.cumsum(ps) / (k + ps.sum())
    ef1[:-1][ys[1:] == ys[:-1]] = -1.0  # a threshold cannot split equal values
    best = int(np.argmax(ef1))
    if not ef1[best] > 0.0:
        return float(ys[0]), 0.0, 0
    hi = ys[best + 1] if best + 1 < n else ys[best] + 1.0
    return float(0.5 * (ys[best] + hi)), float(ef1[best]), best + 1


def estimate_eta0_2d(
    log_t,
    log_r,
    *,
    log_eta=None,
    time=None,
    min_weight: float = 0.02,
    rule: str = "count",
) -> dict:
    """log10 η0 from a 2-D Gaussian mixture in (log10 T, log10 R) and the count rule.

    Zaliapin & Ben-Zion (2013, J. Geophys. Res. 118, 2847–2864) show the joint
    distribution of rescaled time T and distance R of nearest-neighbour links: a
    background mode along a line log T + log R = const and a clustered mode at smaller
    T and R.  A two-component mixture is fitted in that plane
    (:func:`em_two_gaussians_2d`); the component with the smaller mean log10 η is the
    clustered one and its weight φ is the estimated fraction of triggered links.  With
    ``rule="count"`` (default) the threshold is then placed so that a fraction φ of the
    links lies below it (:func:`count_threshold`, on ``log_eta``, default ``log_t +
    log_r``): as many links are kept as the mixture assigns to the clustered mode, taken
    in order of η.  With ``rule="expected-f1"`` (the default of map distances) it is
    the cut in order of η that maximises the F1 expected under the posterior
    probabilities of the clustered component (:func:`expected_f1_threshold`).

    Above :data:`EXACT_MAX` links the mixture is fitted to every k-th link in time order
    (``time``; row order without it), k = ceil(n / EXACT_MAX); the count is taken on all
    links.

    Returns a dict with ``method`` ("mixture2d" or "fallback" when a component collapses
    or weighs less than ``min_weight``; the caller then supplies the value),
    ``log10_eta0``, ``clustered_fraction``, ``weights``, ``means``, ``covariances``,
    ``n_fit``, ``reason`` and ``rule`` (with ``"expected-f1"`` also ``expected_f1`` and
    ``kept``, the number of links below η0).
    """
    if rule not in RULES_2D:
        raise ValueError(f"estimate_eta0_2d: rule={rule!r}; expected one of {RULES_2D}")
    log_t = np.asarray(log_t, dtype=np.float64)
    log_r = np.asarray(log_r, dtype=np.float64)
    log_eta = log_t + log_r if log_eta is None else np.asarray(log_eta, dtype=np.float64)
    ok = np.isfinite(log_t) & np.isfinite(log_r) & np.isfinite(log_eta)
    X = np.c_[log_t[ok], log_r[ok]]
    n = X.shape[0]
    if n < 2:
        return {"method": "fallback", "reason": f"only {n} finite (T, R) pairs", "n_fit": n}
    fit_rows = np.arange(n)
    if n > EXACT_MAX:
        order = np.argsort(np.asarray(time)[ok], kind="stable") if time is not None else fit_rows
        fit_rows = order[:: int(np.ceil(n / EXACT_MAX))]
    w, mu, cov, _, loglik, collapsed = em_two_gaussians_2d(X[fit_rows])
    out = {
        "n_fit": int(fit_rows.size),
        "weights": w.tolist(),
        "means": mu.tolist(),
        "covariances": cov.tolist(),
        "loglik": float(loglik),
        "reason": "",
    }
    if collapsed or w.min() < min_weight:
        why = "a component collapsed" if collapsed else f"a weight is below {min_weight}"
        out.update(method="fallback", reason=f"2-D mixture: {why}")
        return out
    phi = float(w[0])
    out.update(method="mixture2d", clustered_fraction=phi, rule=rule)
    if rule == "count":
        out["log10_eta0"] = count_threshold(log_eta[ok], phi)
        return out
    logp = np.c_[_log_gauss_2d(X, w[0], mu[0], cov[0]), _log_gauss_2d(X, w[1], mu[1], cov[1])]
    p = np.exp(logp[:, 0] - np.logaddexp(logp[:, 0], logp[:, 1]))
    value, ef1, kept = expected_f1_threshold(log_eta[ok], p)
    out.update(log10_eta0=value, expected_f1=ef1, kept=kept)
    return out


def randomization_test(log_eta, randomized, quantile: float = RANDOM_QUANTILE) -> dict:
    """Excess of close links over time-randomized copies of the catalogue.

    ``randomized`` holds the log10 η of the links of each copy (same positions and
    magnitudes, times uniform over the record: Zaliapin & Ben-Zion 2020, J. Geophys.
    Res. 125, e2018JB017120, use such randomized catalogues as the background without
    triggering).  g is the ``quantile`` of all copies pooled; the statistic is the
    fraction of links below g, and

        z = (s_obs − mean s_k) / max(sd s_k, sqrt(q (1 − q) / n))

    with s_k the same fraction in copy k (the binomial floor guards against few copies).
    """
    y = np.asarray(log_eta, dtype=np.float64)
    y = y[np.isfinite(y)]
    copies = [np.asarray(c, dtype=np.float64) for c in randomized]
    copies = [c[np.isfinite(c)] for c in copies]
    pool = np.concatenate(copies) if copies else np.empty(0)
    if pool.size == 0 or y.size == 0:  # nothing to compare with: no evidence either way
        return {"n_copies": len(copies), "quantile": float(quantile), "z": float("nan")}
    g = float(np.quantile(pool, quantile))
    s_obs = float(np.mean(y < g))
    s_k = np.array([np.mean(c < g) for c in copies])
    sd = float(s_k.std(ddof=1)) if s_k.size > 1 else 0.0
    scale = max(sd, float(np.sqrt(quantile * (1.0 - quantile) / max(y.size, 1))))
    return {
        "n_copies": len(copies),
        "quantile": float(quantile),
        "log10_eta_q": g,
        "observed_fraction": s_obs,
        "random_fraction_mean": float(s_k.mean()),
        "random_fraction_sd": sd,
        "z": float((s_obs - s_k.mean()) / scale),
    }


def n_random_copies(n_events: int) -> int:
    """Copies for the randomization test: 9 up to 2e4 events, down to 2 at 1e5 and above."""
    return int(min(N_RANDOM_MAX, max(2, 200_000 // max(int(n_events), 1))))


def estimate_eta0_auto(
    log_eta,
    log_t,
    log_r,
    randomized,
    *,
    time=None,
    method: str = "auto",
    rule: str = "antimode",
    fallback_nsigma: float = 2.0,
    min_weight: float = 0.02,
    min_links: int = 20,
    rule2d: str = "count",
) -> dict:
    """The default threshold of :func:`labquake.catalog.cluster_events`.

    Parameters
    ----------
    log_eta, log_t, log_r : array_like of shape (n,)
        log10 η, T and R of the links (same rows; non-finite values are ignored).
    randomized : callable
        ``randomized(k)`` returns a list of k arrays, the log10 η of the links of k
        time-randomized copies of the catalogue (called only when needed).
    time : array_like of shape (n,), optional
        Times of the links' children (the subsample order of the 2-D fit).
    method : {"auto", "mixture1d", "mixture2d"}
        ``"mixture1d"``: :func:`estimate_eta0` alone (the default before the 2-D
        mixture); ``"mixture2d"``: :func:`estimate_eta0_2d` without the 1-D and
        randomization steps; ``"auto"``: the rule below.
    rule, fallback_nsigma, min_weight, min_links :
        As in :func:`estimate_eta0`.
    rule2d : {"count", "expected-f1"}, default "count"
        How the 2-D mixture places η0 (:func:`estimate_eta0_2d`).  ``"expected-f1"``
        (what :func:`~labquake.catalog.cluster_events` uses with map distances) also
        changes step 1: a clear dip only says that the catalogue is clustered, and the
        threshold still comes from the 2-D mixture (the 1-D antimode if that collapses).

    The rule (``"auto"``):

    1. Fit the 1-D mixture (:func:`estimate_eta0`).  When it is bimodal and its
       :func:`dip_ratio` is at most :data:`DIP_MAX`, the modes are clearly separated:
       use its threshold (``rule``, antimode by default).
    2. Otherwise compare the links with time-randomized copies
       (:func:`randomization_test`, :func:`n_random_copies` copies).  When z <
       :data:`Z_MIN` the catalogue is not more clustered than its randomized copies: the
       fallback μ − kσ of :func:`estimate_eta0`.
    3. Otherwise use the 2-D mixture with the count rule (:func:`estimate_eta0_2d`).

    Returns
    -------
    dict
        ``method`` ("mixture", "mixture2d" or "fallback"), ``log10_eta0``, ``reason``
        (why the fallback was used), ``threshold_method``, ``choice`` (which step
        decided and why), and the parts: ``mixture1d`` (the 1-D fit), ``dip_ratio``,
        ``randomization``, ``mixture2d``.  The 1-D fit's keys are also at the top level
        when it gives the threshold (as :func:`estimate_eta0` returns them).
    """
    if method not in THRESHOLD_METHODS:
        raise ValueError(
            f"cluster_events: threshold_method={method!r}; expected one of {THRESHOLD_METHODS}"
        )
    if rule2d not in RULES_2D:
        raise ValueError(f"estimate_eta0_auto: rule2d={rule2d!r}; expected one of {RULES_2D}")
    y = np.asarray(log_eta, dtype=np.float64)
    fit1 = estimate_eta0(
        y, rule=rule, fallback_nsigma=fallback_nsigma, min_weight=min_weight, min_links=min_links
    )
    if method == "mixture1d":
        return {**fit1, "threshold_method": method, "choice": "1-D mixture (mixture1d)"}
    finite = np.isfinite(y)
    n = int(finite.sum())
    fallback_value = fit1["log10_eta0"]
    if fit1["method"] == "mixture":  # the fallback value of a bimodal sample, for step 2
        fallback_value = fit1["single"]["mean"] - float(fallback_nsigma) * fit1["single"]["sigma"]
    out: dict = {"threshold_method": method, "n": n, "mixture1d": fit1}

    def fallback(reason, choice):
        out.update(method="fallback", log10_eta0=float(fallback_value), reason=reason)
        out["choice"] = choice
        return out

    if n < min_links:
        return fallback(fit1["reason"] or f"only {n} links", "too few links")
    clear_dip = False
    if method == "auto":
        ratio = dip_ratio(fit1)
        out["dip_ratio"] = ratio
        clear_dip = fit1["method"] == "mixture" and ratio <= DIP_MAX
        dip_text = f"1-D mixture with a clear dip (dip ratio {ratio:.2f} <= {DIP_MAX})"
        if clear_dip and rule2d == "count":
            out.update({k: v for k, v in fit1.items() if k not in out})
            out["choice"] = dip_text
            return out
    if method == "auto" and clear_dip:
        choice = dip_text + "; clustered; 2-D mixture, expected-F1 threshold"
    elif method == "auto":
        from_1d = (
            f"1-D mixture without a clear dip (dip ratio {ratio:.2f} > {DIP_MAX})"
            if fit1["method"] == "mixture"
            else f"1-D mixture not bimodal ({fit1['reason']})"
        )
        test = randomization_test(y[finite], randomized(n_random_copies(n)))
        out["randomization"] = test
        if not test["z"] >= Z_MIN:
            return fallback(
                f"no more close links than in time-randomized copies (z = {test['z']:.2f} "
                f"< {Z_MIN})",
                from_1d + "; not clustered",
            )
        choice = from_1d + f"; clustered (randomization z = {test['z']:.1f}); 2-D mixture"
        if rule2d != "count":
            choice += ", expected-F1 threshold"
    else:
        choice = "2-D mixture (mixture2d)"
    t_links = None if time is None else np.asarray(time)[finite]
    lt = np.asarray(log_t, dtype=np.float64)[finite]
    lr = np.asarray(log_r, dtype=np.float64)[finite]
    fit2 = estimate_eta0_2d(
        lt, lr, log_eta=y[finite], time=t_links, min_weight=min_weight, rule=rule2d
    )
    out["mixture2d"] = fit2
    if fit2["method"] != "mixture2d" and clear_dip:  # the 1-D antimode after all
        out.update({k: v for k, v in fit1.items() if k not in out})
        out["choice"] = f"{dip_text}; the 2-D mixture failed ({fit2['reason']})"
        return out
    if fit2["method"] != "mixture2d":
        return fallback(fit2["reason"], choice)
    out.update(method="mixture2d", log10_eta0=fit2["log10_eta0"], reason="", choice=choice)
    return out
