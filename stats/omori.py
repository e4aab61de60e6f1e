r"""Omori–Utsu decay of aftershock (and, inverted, foreshock) rates by maximum likelihood.

The rate of events at time :math:`t` after a mainshock is :math:`\lambda(t) = K/(t + c)^p`.
For the event times :math:`t_i` observed in the window :math:`[S, T]` the log-likelihood of
the non-homogeneous Poisson process is (Ogata 1983)

.. math::

    \ell(K, c, p) = n \ln K - p \sum_{i=1}^n \ln(t_i + c) - K A(c, p), \qquad
    A(c, p) = \int_S^T \frac{dt}{(t + c)^p} = \int_{\ln(S+c)}^{\ln(T+c)} e^{(1-p) y}\, dy .

It is maximised over :math:`(\ln K, \ln c, p)` with the analytic gradient and Hessian
(trust-region Newton, started from the best point of a grid of the likelihood profiled in
:math:`K`, :math:`\hat K = n / A`).  Standard errors are the square roots of the diagonal of
the inverse observed information :math:`-\nabla^2 \ell` at the optimum, in
:math:`(K, c, p)`.  The integrals :math:`\int y^k e^{(1-p)y} dy` (:math:`k = 0, 1, 2`) that
the derivatives need are evaluated by 96-point Gauss–Legendre quadrature in
:math:`y = \ln(t + c)`, which stays accurate at :math:`p = 1` where the closed forms cancel.

Foreshocks (inverse Omori law): the rate at time :math:`\tau = -t` *before* the mainshock is
:math:`K/(\tau + c)^p`; :func:`inverse_omori_fit` fits it to negative times.

Reference
---------
Ogata, Y. (1983), Estimation of the parameters in the modified Omori formula for aftershock
frequencies by the maximum likelihood procedure, J. Phys. Earth 31, 115–124.
Utsu, T., Ogata, Y. & Matsu'ura, R. S. (1995), J. Phys. Earth 43, 1–33.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize

from labquake.data_schema.catalog_io import in_schema_units

from ._validate import as_float_array, as_scalar, rng_from

_NODES, _WEIGHTS = np.polynomial.legendre.leggauss(96)
# The region searched: beyond it an "Omori" law is an exponential in disguise.  On a window
# longer than the sequence (events that stop before t_end) the likelihood grows without
# bound along c, p -> infinity with p/c fixed, K/(t+c)^p -> exp(-p t/c) (and along p -> -inf
# for a rate that does not decay); the optimiser then overflowed (NaN Hessian inside scipy)
# or stopped anywhere on that ridge.  The fit stops at |p| <= _P_MAX, c <= _C_MAX t_end and
# raises instead.
_P_MAX = 10.0
# the smallest chance of an empty end of the window under the fitted law that a fit accepts
# (:func:`_check_end_gap`): one fit in a million of a true Omori sequence is refused
END_GAP_CHANCE = 1e-6
_C_MAX = 100.0  # in units of the window end


@dataclass(frozen=True)
class OmoriFit:
    """Maximum-likelihood Omori–Utsu parameters.

    Attributes
    ----------
    K : float
        Productivity [s^(p-1)]: the rate is K/(t + c)^p events per second (for stacked
        families, the sum of theirs).
    c : float
        Time offset [s].
    p : float
        Decay exponent [1].
    K_err, c_err, p_err : float
        Standard errors from the inverse observed information.
    n : int
        Number of events in the window.
    loglik : float
        Log-likelihood at the optimum.
    cov : ndarray of shape (3, 3)
        Covariance of ``(K, c, p)``.
    converged : bool
        Whether the fit is a maximum with standard errors: the optimiser reached a
        stationary point, no parameter is at a bound of the search, the covariance is
        positive definite and the errors are finite.  When False, ``reason`` says which
        failed, and the parameters and errors are not estimates to report.
    t_start, t_end : float
        The fitted window [s] (in time before the mainshock for inverse Omori).
    c_at_boundary : bool
        The maximum lies on the boundary c → 0 (c below 1e-9 of the window end): the
        sequence shows no resolvable onset time, ``c_err`` is undefined (NaN) and the fit
        is not converged (the likelihood still rises towards the bound).
    reason : str
        Why the fit did not converge ("" when it did).
    """

    K: float
    c: float
    p: float
    K_err: float
    c_err: float
    p_err: float
    n: int
    loglik: float
    cov: np.ndarray
    converged: bool
    t_start: float
    t_end: float
    c_at_boundary: bool = False
    reason: str = ""

    def rate(self, t):
        """Fitted rate [1/s] at times ``t`` [s]."""
        return omori_rate(t, self.K, self.c, self.p)


def omori_rate(t, K: float, c: float, p: float):
    """Omori–Utsu rate ``K / (t + c)**p`` [1/s] at times ``t`` [s] after the mainshock."""
    return K / (np.asarray(t, dtype=np.float64) + c) ** p


def _integrals(c: float, p: float, t_start: float, t_end: float) -> np.ndarray:
    """``[J0, J1, J2]``, ``Jk = integral of y**k exp((1-p) y) dy`` over ``[ln(S+c), ln(T+c)]``."""
    lo, hi = math.log(t_start + c), math.log(t_end + c)
    y = 0.5 * (hi - lo) * _NODES + 0.5 * (hi + lo)
    # Factoring out the largest exponential keeps the quadrature free of overflow.
    q = 1.0 - p
    top = q * (hi if q > 0 else lo)
    e = np.exp(q * y - top) * (0.5 * (hi - lo)) * _WEIGHTS
    return math.exp(top) * np.array([e.sum(), (y * e).sum(), (y * y * e).sum()])


def _derivatives(times, t_start, t_end, K, c, p):
    """Log-likelihood, gradient and Hessian in ``(K, c, p)``."""
    n = times.size
    J0, J1, J2 = _integrals(c, p, t_start, t_end)
    us, ut = t_start + c, t_end + c
    A = J0
    A_c = ut**-p - us**-p
    A_p = -J1
    A_cc = -p * (ut ** (-p - 1.0) - us ** (-p - 1.0))
    A_cp = -math.log(ut) * ut**-p + math.log(us) * us**-p
    A_pp = J2
    shifted = times + c
    s_log = float(np.log(shifted).sum())
    s_inv = float((1.0 / shifted).sum())
    s_inv2 = float((1.0 / shifted**2).sum())
    ll = n * math.log(K) - p * s_log - K * A
    grad = np.array([n / K - A, -p * s_inv - K * A_c, -s_log - K * A_p])
    hess = np.array(
        [
            [-n / K**2, -A_c, -A_p],
            [-A_c, p * s_inv2 - K * A_cc, -s_inv - K * A_cp],
            [-A_p, -s_inv - K * A_cp, -K * A_pp],
        ]
    )
    return ll, grad, hess


def omori_loglik(times, t_start: float, t_end: float, K: float, c: float, p: float) -> float:
    """Log-likelihood of the Omori–Utsu process for the ``times`` in ``[t_start, t_end]``."""
    t, t_start, t_end = _window(times, t_start, t_end)
    return _derivatives(t, t_start, t_end, K, c, p)[0]


def _window(times, t_start, t_end):
    t = as_float_array("times", times)
    t_start = as_scalar("t_start", t_start, minimum=0.0)
    t_end = as_scalar("t_end", t_end)
    if not t_end > t_start:
        raise ValueError(f"t_end={t_end!r} must be > t_start={t_start!r}")
    return t[(t >= t_start) & (t <= t_end)], t_start, t_end


def omori_fit(times, t_start: float, t_end: float, *, min_events: int = 10) -> OmoriFit:
    """Fit the Omori–Utsu law ``K / (t + c)**p`` by maximum likelihood (Ogata 1983).

    Parameters
    ----------
    times : array_like of shape (n,)
        Event times [s] measured from the mainshock; those outside the window are ignored.
    t_start, t_end : float
        The fitted window [s], ``0 <= t_start < t_end``.
    min_events : int, optional
        Fewest events in the window accepted (three parameters need a few more than three).

    Returns
    -------
    OmoriFit
        ``K``, ``c``, ``p``, their standard errors, the covariance and the log-likelihood;
        ``converged`` False, with the ``reason``, when the point is not a maximum with
        finite errors (c at its bound 0, a covariance that is not positive definite).

    Raises
    ------
    ValueError
        Too few events in the window, a window that is not ``0 <= t_start < t_end``, or no
        maximum with ``|p| < 10`` and ``c < 100 t_end``: the times do not decay as a power
        law in the window (typically a window that runs past the end of the sequence,
        where the likelihood prefers an exponential cut-off, c and p -> infinity).
    """
    t, t_start, t_end = _window(times, t_start, t_end)
    n = t.size
    if n < max(4, int(min_events)):
        raise ValueError(
            f"omori_fit needs at least {max(4, int(min_events))} events in "
            f"[{t_start:g}, {t_end:g}] s; got {n}"
        )
    scale = t_end
    lk0, lc0, p0 = _grid_start(t, t_start, t_end, scale)

    log_c_max = math.log(_C_MAX * scale)

    def negative(theta):
        if not (abs(theta[2]) <= _P_MAX and theta[1] <= log_c_max and np.all(np.isfinite(theta))):
            return math.inf, np.zeros(3), np.eye(3)  # outside: the step is refused
        K, c, p = math.exp(theta[0]), math.exp(theta[1]), theta[2]
        with np.errstate(all="ignore"):
            ll, g, h = _derivatives(t, t_start, t_end, K, c, p)
        if not (math.isfinite(ll) and np.all(np.isfinite(g)) and np.all(np.isfinite(h))):
            return math.inf, np.zeros(3), np.eye(3)
        jac = np.array([K, c, 1.0])
        grad = g * jac
        hess = h * np.outer(jac, jac)
        hess[0, 0] += g[0] * K
        hess[1, 1] += g[1] * c
        return -ll, -grad, -hess

    cache = {}

    def evaluate(theta):
        key = tuple(theta)
        if key not in cache:
            cache.clear()
            cache[key] = negative(theta)
        return cache[key]

    res = optimize.minimize(
        lambda th: evaluate(th)[0],
        np.array([lk0, lc0, p0]),
        jac=lambda th: evaluate(th)[1],
        hess=lambda th: evaluate(th)[2],
        method="trust-exact",
        options={"gtol": 1e-10, "maxiter": 500},
    )
    K, c, p = math.exp(res.x[0]), math.exp(res.x[1]), float(res.x[2])
    if abs(p) > _P_MAX - 0.05 or res.x[1] > log_c_max - 0.05:
        raise ValueError(
            f"omori_fit: no Omori-Utsu maximum in [{t_start:g}, {t_end:g}] s: the likelihood "
            f"keeps growing towards c -> infinity, |p| -> infinity (reached p = {p:.3g}, "
            f"c = {c:.3g} s), the limit of an exponential rate: the events do not decay as a "
            f"power law in this window (do they stop before it ends? last at "
            f"{float(t.max()):g} s). Fit a window inside the sequence."
        )
    ll, _, hess = _derivatives(t, t_start, t_end, K, c, p)
    # trust-exact stops with "bad approximation" once rounding dominates; the gradient in
    # (ln K, ln c, p), of order n * eps there, says whether that is the optimum.
    stationary = bool(res.success) or float(np.max(np.abs(res.jac))) <= 1e-6 * n
    try:
        cov = np.linalg.inv(-hess)
    except np.linalg.LinAlgError:
        cov = np.full((3, 3), np.nan)
    err = np.sqrt(np.where(np.diag(cov) > 0, np.diag(cov), np.nan))
    # c ran to zero: the likelihood is flat in ln c there and the information not invertible
    at_boundary = c < 1e-9 * abs(t_end)
    if at_boundary:
        err[1] = np.nan
    else:  # (a fit at the boundary is flagged already: not converged)
        _check_end_gap(t, t_start, t_end, K, c, p)
    reasons = []
    if not stationary:
        reasons.append(f"the optimiser stopped away from a stationary point ({res.message})")
    if at_boundary:
        reasons.append(f"c = {c:.3g} s is at its lower bound 0 (no resolvable onset: the "
                       "likelihood still rises towards c = 0)")  # fmt: skip
    if not _positive_definite(cov):
        reasons.append("the covariance is not positive definite (not a maximum in every "
                       "direction)")  # fmt: skip
    if not np.all(np.isfinite(err)):
        names = [k for k, e in zip(("K_err", "c_err", "p_err"), err, strict=True)
                 if not math.isfinite(e)]  # fmt: skip
        reasons.append(f"{', '.join(names)} not finite")
    return OmoriFit(
        K, c, p, float(err[0]), float(err[1]), float(err[2]), n, float(ll), cov,
        not reasons, t_start, t_end, bool(at_boundary), "; ".join(reasons),
    )  # fmt: skip


def _check_end_gap(t, t_start, t_end, K, c, p) -> None:
    """Refuse a window whose end runs past the sequence's.

    Under the fitted law the n times, transformed by its integral Λ, are uniform on
    [0, Λ(t_start, t_end)]: an empty end of the window holding a fraction f of Λ has the
    chance (1 - f)**n.  Below END_GAP_CHANCE the events stopped before the window ends
    (the record, or the sequence, ended there), and the fit, which bends p up to explain
    the silence (p = 1.39 for a true 1.1 on a window ten times too long), is not one.
    """
    last = float(t.max())
    total = K * float(_integrals(c, p, t_start, t_end)[0])
    gap = K * float(_integrals(c, p, last, t_end)[0])
    fraction = min(max(gap / total, 0.0), 1.0)
    log_chance = t.size * math.log1p(-fraction) if fraction < 1.0 else -math.inf
    if log_chance < math.log(END_GAP_CHANCE):
        raise ValueError(
            f"omori_fit: no event in [{last:g}, {t_end:g}] s, the end of the window, where "
            f"the fitted law expects {gap:.3g} of the {t.size} (a chance of "
            f"{math.exp(log_chance):.2g}): the window runs past the end of the sequence; "
            f"fit a window that ends by its last event ({last:g} s)"
        )


def _positive_definite(cov: np.ndarray) -> bool:
    """Whether ``cov`` is a covariance: finite, positive variances, and its correlation
    matrix (free of the parameters' scales) has a Cholesky factor."""
    d = np.diag(cov)
    if not (np.all(np.isfinite(cov)) and np.all(d > 0)):
        return False
    scale = np.sqrt(d)
    try:
        np.linalg.cholesky(0.5 * (cov + cov.T) / np.outer(scale, scale))
    except np.linalg.LinAlgError:
        return False
    return True


def _grid_start(t, t_start, t_end, scale):
    """Best ``(ln K, ln c, p)`` on a grid of the likelihood profiled in K."""
    n = t.size
    log_c = np.linspace(math.log(1e-5 * scale), math.log(0.5 * scale), 24)
    ps = np.linspace(0.2, 2.5, 24)
    best = (-math.inf, 0.0, 0.0)
    for lc in log_c:
        c = math.exp(lc)
        s_log = float(np.log(t + c).sum())
        for p in ps:
            A = _integrals(c, p, t_start, t_end)[0]
            ll = n * math.log(n / A) - n - p * s_log
            if ll > best[0]:
                best = (ll, lc, p)
    _, lc, p = best
    A = _integrals(math.exp(lc), p, t_start, t_end)[0]
    return math.log(n / A), lc, p


def inverse_omori_fit(times, t_start: float, t_end: float, **options) -> OmoriFit:
    """Fit the inverse Omori law ``K / (-t + c)**p`` to foreshock times before a mainshock.

    Parameters
    ----------
    times : array_like of shape (n,)
        Event times [s] relative to the mainshock, negative before it.
    t_start, t_end : float
        The window [s], ``t_start < t_end <= 0`` (e.g. ``-1e-3, -1e-6``).
    **options
        Passed to :func:`omori_fit`.

    Returns
    -------
    OmoriFit
        Parameters of the rate against the time before the mainshock; ``t_start`` and
        ``t_end`` of the result are the window in that time, ``-t_end`` and ``-t_start``.
    """
    t = as_float_array("times", times)
    t_start = as_scalar("t_start", t_start)
    t_end = as_scalar("t_end", t_end)
    if not t_start < t_end <= 0:
        raise ValueError(
            f"inverse_omori_fit needs t_start < t_end <= 0 (times before the mainshock); "
            f"got t_start={t_start!r}, t_end={t_end!r}"
        )
    return omori_fit(-t, -t_end, -t_start, **options)


def simulate_omori(K: float, c: float, p: float, t_start: float, t_end: float, seed=None):
    """Event times [s] of an Omori–Utsu Poisson process in ``[t_start, t_end]``, sorted.

    The count is Poisson with mean ``K A(c, p)``; given the count, ``y = ln(t + c)`` has the
    truncated exponential density proportional to ``exp((1 - p) y)``, sampled by inversion.
    """
    rng = rng_from(seed)
    A = _integrals(c, p, t_start, t_end)[0]
    n = rng.poisson(K * A)
    lo, hi = math.log(t_start + c), math.log(t_end + c)
    u = rng.random(n)
    q, span = 1.0 - p, hi - lo
    if abs(q * span) < 1e-12:
        y = lo + u * span
    elif q > 0:
        y = hi + np.log(u + (1.0 - u) * math.exp(-q * span)) / q
    else:
        y = lo + np.log1p(u * math.expm1(q * span)) / q
    return np.sort(np.exp(y) - c)


def sequence_times(
    events, role: str = "aftershock", *, reference: str = "mainshock", origin: str = "t_hypo"
) -> np.ndarray:
    """Times [s] of family members relative to a reference event of their family, stacked.

    Parameters
    ----------
    events : pandas.DataFrame
        A clustered catalogue (columns ``family_id``, ``role``, ``t_hypo``; ``t_end`` for
        ``origin="t_end"``).
    role : {"aftershock", "foreshock"}
        Which members to return; aftershock times are positive, foreshock times negative.
    reference : {"mainshock", "first"}
        ``"mainshock"``: times of the members with ``role`` from their family's mainshock
        (the largest event).  ``"first"``: times of every later member (foreshocks,
        mainshock and aftershocks) from the family's first event, the root of its tree —
        in a triggering model, and in :func:`labquake.catalog.synthetic.gr_sequence`,
        the event whose offspring follow Omori, which is often not the largest one
        (a triggered event bigger than its trigger becomes the mainshock).
        Only ``role="aftershock"`` goes with it.
    origin : {"t_hypo", "t_end"}
        Time of the reference event that is zero: its hypocentre time or its end.  The end
        suits lab events whose rupture lasts as long as c (µs): offspring start after it.

    Returns
    -------
    ndarray of shape (k,)
        Stacked relative times of all families, sorted.
    """
    if role not in ("aftershock", "foreshock"):
        raise ValueError(f"role must be 'aftershock' or 'foreshock'; got {role!r}")
    events = in_schema_units(events, "sequence_times")  # (the times returned are in s)
    if reference not in ("mainshock", "first"):
        raise ValueError(f"reference must be 'mainshock' or 'first'; got {reference!r}")
    if origin not in ("t_hypo", "t_end"):
        raise ValueError(f"origin must be 't_hypo' or 't_end'; got {origin!r}")
    if reference == "first" and role != "aftershock":
        raise ValueError("reference='first' stacks the members after the first event: "
                         "role must be 'aftershock'")  # fmt: skip
    needed = ("family_id", "role", "t_hypo") + (("t_end",) if origin == "t_end" else ())
    missing = [c for c in needed if c not in events.columns]
    if missing:
        raise ValueError(f"events lacks column(s) {missing}; cluster the catalogue first")
    if reference == "mainshock":
        heads = events[events["role"] == "mainshock"]
        members = events[events["role"] == role]
    else:
        grouped = events[events["role"] != "isolated"]
        grouped = grouped.sort_values("t_hypo", kind="stable")
        first = ~grouped["family_id"].duplicated(keep="first")
        heads, members = grouped[first], grouped[~first]
    ref = heads.set_index("family_id")[origin]
    members = members[members["family_id"].isin(ref.index)]
    rel = members["t_hypo"].to_numpy(float) - ref.loc[members["family_id"]].to_numpy(float)
    return np.sort(rel)
