"""b-more-positive (Lippiello & Petrillo 2024) and Weichert (1980).

The first part needs only labquake: definitions against direct loops, recovery of known
parameters, the statistics of the errors, and the error messages.  The second part checks
the same input against SeismoStats (``pip install labquake[compare]``; skipped without it)
on its own test data and on synthetic catalogues.
"""

import contextlib
import io
import math
import re
import types
import warnings

import numpy as np
import pytest

from labquake.stats import b_more_positive, b_value, b_weichert, simulate_magnitudes
from labquake.stats.b_more_positive import next_larger

LN10 = math.log(10.0)

# The example of SeismoStats' documentation (BMorePositiveBValueEstimator) and the
# magnitudes of its bootstrap test (seismostats/analysis/bvalue/tests/test_bvalues.py), with
# the values SeismoStats 1.0 gives for them.
# fmt: off
DOC_MAGNITUDES = [2.0, 2.5, 2.1, 2.2, 2.5, 2.2, 2.6, 2.3, 2.7, 2.2, 2.4, 2.0,
                  2.7, 2.2, 2.3, 2.1, 2.4, 2.6, 2.2, 2.2, 2.7, 2.4, 2.2, 2.5]
BOOT_MAGNITUDES = [
    1.0, 1.4, 2.0, 1.0, 1.1, 1.4, 1.5, 1.1, 1.1, 2.1, 1.0, 1.3, 1.3, 1.8, 1.1, 3.9, 1.0, 2.3,
    1.2, 1.0, 1.0, 1.2, 1.6, 2.0, 1.8, 1.2, 2.1, 1.6, 2.1, 2.1, 2.1, 1.1, 2.2, 1.0, 1.2, 1.1,
    1.3, 2.3, 1.4, 1.2, 1.1, 1.3, 1.1, 1.4, 1.6, 1.1, 1.2, 1.2, 1.1, 1.8, 1.6, 1.5, 1.2, 1.3,
    1.2, 1.6, 1.5, 2.2, 1.0, 1.1, 1.0, 1.1, 1.2, 1.3, 1.1, 1.0, 1.2, 1.4, 1.1, 1.1, 1.4, 1.6,
    1.9, 1.1, 1.0, 1.3, 1.3, 1.0, 1.3, 1.6, 1.0, 1.5, 3.2, 1.5, 1.0, 1.9, 1.9, 1.1, 2.6, 1.2,
    1.0, 1.0, 1.2, 1.0, 1.0, 1.2, 1.3, 1.1, 1.9, 1.2,
]
# fmt: on


def _more_positive_loop(m, mc, delta_m, dmc, times=None, weights=None):
    """b-more-positive written out from its definition, event by event."""
    m = np.asarray(m, float)
    w = np.ones(m.size) if weights is None else np.asarray(weights, float)
    order = np.arange(m.size) if times is None else np.argsort(times, kind="stable")
    events = [(m[i], w[i]) for i in order if m[i] >= mc - delta_m / 2 - 1e-9]
    diffs, wts = [], []
    for i, (mi, _) in enumerate(events):
        for mj, wj in events[i + 1 :]:
            if mj - mi >= dmc - delta_m / 2:
                d = mj - mi
                diffs.append(round(d / delta_m) * delta_m if delta_m > 0 else d)
                wts.append(wj)
                break
    mean = sum(d * x for d, x in zip(diffs, wts, strict=True)) / sum(wts)
    beta = math.log(1 + delta_m / (mean - dmc)) / delta_m if delta_m else 1 / (mean - dmc)
    return beta / LN10, len(diffs)


def _stai(m, window=3, drop=0.3):
    """Short-term incompleteness: within ``window`` events after a recorded event, only
    events larger than it minus ``drop`` are recorded."""
    keep = np.zeros(m.size, bool)
    last, k_last = -np.inf, -window - 1
    for i, x in enumerate(m):
        if i - k_last > window or x >= last - drop:
            keep[i], last, k_last = True, x, i
    return m[keep]


# --------------------------------------------------------------------------- next_larger


@pytest.mark.parametrize("n", [0, 1, 2, 3, 7, 8, 9, 63, 64, 65, 300])
def test_next_larger_matches_a_loop(n):
    rng = np.random.default_rng(n)
    for _ in range(10):
        m = rng.integers(0, 8, n).astype(float)
        c = m + rng.integers(-2, 4, n)
        expected = np.full(n, -1)
        for i in range(n):
            later = np.flatnonzero(m[i + 1 :] >= c[i])
            if later.size:
                expected[i] = i + 1 + later[0]
        assert np.array_equal(next_larger(m, c), expected)


# ------------------------------------------------------------------------ b-more-positive


@pytest.mark.parametrize(
    "b, mc, delta_m, dmc", [(1.0, 1.0, 0.1, None), (0.6, -0.5, 0.2, 0.4), (1.4, 2.0, 0.0, 0.1)]
)
def test_more_positive_equals_its_definition(b, mc, delta_m, dmc):
    rng = np.random.default_rng(3)
    m = simulate_magnitudes(600, b, mc - 3 * max(delta_m, 0.1), delta_m, seed=rng)
    t = rng.permutation(m.size).astype(float)
    w = rng.uniform(0.2, 3.0, m.size)
    d = delta_m if dmc is None else dmc
    for kwargs in ({}, {"times": t}, {"weights": w}, {"times": t, "weights": w}):
        ours = b_more_positive(m, mc, delta_m, dmc=dmc, n_bootstrap=0, **kwargs)
        b_loop, n_loop = _more_positive_loop(m, mc, delta_m, d, **kwargs)
        assert ours.b == pytest.approx(b_loop, rel=1e-12), kwargs
        assert ours.n == n_loop
        assert ours.method == "more_positive" and math.isnan(ours.std)


def test_more_positive_seismostats_documented_values():
    # without SeismoStats installed: the numbers its documentation and tests state
    assert b_more_positive(DOC_MAGNITUDES, 2.0, 0.1, dmc=0.2).b == pytest.approx(
        2.253092817258629, rel=1e-12
    )
    fit = b_more_positive(BOOT_MAGNITUDES, 1.0, 0.1, n_bootstrap=100, seed=213)
    assert fit.std == pytest.approx(0.21440113919807524, rel=1e-12)
    assert fit.std_bootstrap == fit.std and fit.std_method == "bootstrap"


def test_more_positive_ignores_order_given_times_and_events_below_mc():
    rng = np.random.default_rng(4)
    m = simulate_magnitudes(2000, 1.2, 0.5, 0.1, seed=rng)
    ref = b_more_positive(m, 0.5, 0.1, n_bootstrap=20, seed=1)
    perm = rng.permutation(m.size)
    shuffled = b_more_positive(m[perm], 0.5, 0.1, times=perm, n_bootstrap=20, seed=1)
    assert (shuffled.b, shuffled.n, shuffled.std) == (ref.b, ref.n, ref.std)
    # events below mc - delta_m/2 (and NaN) anywhere in the sequence change nothing
    small = np.insert(m, rng.integers(0, m.size, 300), rng.choice([0.1, 0.2, 0.3, np.nan], 300))
    more = b_more_positive(small, 0.5, 0.1, n_bootstrap=20, seed=1)
    assert (more.b, more.n, more.std) == (ref.b, ref.n, ref.std)
    # but the order matters: reversed in time it is another estimate
    assert b_more_positive(m[::-1], 0.5, 0.1, n_bootstrap=0).b != ref.b


def test_more_positive_weights_of_the_later_event():
    # pairs: 1.0 -> 1.2 (0.2), 1.2 -> 1.5 (0.3), 1.1 -> 1.5 (0.4); 1.5 has no partner
    m = [1.0, 1.2, 1.1, 1.5]
    w = [5.0, 1.0, 7.0, 3.0]
    few = {"n_bootstrap": 0, "warn_below": 0}  # (three differences: warned about otherwise)
    fit = b_more_positive(m, 1.0, 0.1, weights=w, **few)
    mean = (0.2 * 1.0 + 0.3 * 3.0 + 0.4 * 3.0) / 7.0
    assert fit.n == 3
    assert fit.b == pytest.approx(math.log(1 + 0.1 / (mean - 0.1)) / 0.1 / LN10, rel=1e-12)
    # a uniform weight changes nothing
    uniform = b_more_positive(m, 1.0, 0.1, weights=[0.5] * 4, **few)
    assert uniform.b == pytest.approx(b_more_positive(m, 1.0, 0.1, **few).b, rel=1e-14)


def test_fewer_than_ten_warn_as_b_value_does():
    from labquake.stats import MIN_EVENTS_B

    assert MIN_EVENTS_B == 10
    # 8 events, each but the last followed by a larger one: 7 differences
    m = np.round([1.0, 1.2, 1.1, 1.5, 1.3, 1.7, 1.4, 2.0], 1)
    t = np.arange(m.size, dtype=float)
    cases = [
        (lambda **kw: b_more_positive(m, 1.0, 0.1, n_bootstrap=0, **kw),
         r"b_more_positive: b = [\d.]+ from n = 7 more-positive magnitude differences, "
         r"fewer than 10: its error is of the order of b itself"),
        (lambda **kw: b_weichert(m, t, 1.0, 0.0, 0.1, end_time=10.0, **kw),
         r"b_weichert: b = [\d.]+ ± [\d.]+ from n = 8 complete events, fewer than 10: its "
         r"error is of the order of b itself"),
    ]  # fmt: skip
    for estimate, message in cases:
        with pytest.warns(UserWarning, match=message) as rec:
            fit = estimate()
        assert len(rec) == 1 and rec[0].filename == __file__  # the caller's line
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            assert estimate(warn_below=0).b == fit.b  # 0: never, and the same estimate
    # ten or more: silent
    many = np.round(np.concatenate([m, [1.1, 1.6, 1.2, 1.8]]), 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert b_more_positive(many, 1.0, 0.1, n_bootstrap=0).n >= 10
        assert b_weichert(many, np.arange(many.size, dtype=float), 1.0, 0.0, 0.1).n == 12


@pytest.mark.parametrize("b", [0.7, 1.0, 1.5])
def test_more_positive_recovers_b(b):
    m = simulate_magnitudes(20000, b, 1.0, 0.1, seed=int(10 * b))
    fit = b_more_positive(m, 1.0, 0.1, n_bootstrap=100, seed=0)
    assert fit.n > 19000  # nearly every event finds a larger one later
    assert abs(fit.b - b) < 4 * fit.std
    assert fit.std < 0.04 * b


def test_more_positive_bootstrap_error_is_the_spread():
    # over independent catalogues the bootstrap error matches the spread of b; the
    # Shi-Bolt error of the (correlated) differences would be about half of it
    rng = np.random.default_rng(8)
    bs, boot = [], []
    for r in range(300):
        m = simulate_magnitudes(400, 1.0, 1.0, 0.1, seed=rng)
        fit = b_more_positive(m, 1.0, 0.1, n_bootstrap=100 if r < 40 else 0, seed=r)
        bs.append(fit.b)
        if r < 40:
            boot.append(fit.std)
    ratio = np.median(boot) / np.std(bs, ddof=1)
    assert 0.8 < ratio < 1.2, ratio


def test_more_positive_robust_to_short_term_incompleteness():
    m = _stai(simulate_magnitudes(30000, 1.0, 0.0, 0.1, seed=11))
    assert 0.4 < m.size / 30000 < 0.7
    classic = b_value(m, 0.0, 0.1)
    more = b_more_positive(m, 0.0, 0.1, n_bootstrap=100, seed=0)
    assert abs(classic.b - 1.0) > 20 * classic.std  # the missing small events bias it
    assert abs(more.b - 1.0) < 4 * more.std


def test_more_positive_errors():
    m = simulate_magnitudes(200, 1.0, 1.0, 0.1, seed=0)
    with pytest.raises(ValueError, match="delta_m must be >= 0"):
        b_more_positive(m, 1.0, -0.1)
    with pytest.raises(ValueError, match="dmc must be >= 0"):
        b_more_positive(m, 1.0, 0.1, dmc=-0.1)
    with pytest.raises(ValueError, match="multiple of delta_m"):
        b_more_positive(m, 1.0, 0.1, dmc=0.15)
    with pytest.raises(ValueError, match="at least 2 pairs"):
        b_more_positive([], 1.0, 0.1)
    with pytest.raises(ValueError, match="at least 2 pairs"):
        b_more_positive(m, 9.0, 0.1)
    with pytest.raises(ValueError, match="at least 2 pairs"):
        b_more_positive([1.5, 1.4, 1.3, 1.2], 1.0, 0.1)  # decreasing: no later larger one
    with pytest.raises(ValueError, match="not binned"):
        b_more_positive(m + 0.03 * (np.arange(m.size) % 2), 1.0, 0.1)
    with pytest.raises(ValueError, match=re.escape("mc=1.05 is not on the magnitude grid")):
        b_more_positive(m, 1.05, 0.1)
    with pytest.raises(ValueError, match="lowest bin"):
        b_more_positive([1.0, 1.1, 1.0, 1.1, 1.0, 1.1], 1.0, 0.1)
    with pytest.raises(ValueError, match="weights has shape"):
        b_more_positive(m, 1.0, 0.1, weights=np.ones(3))
    with pytest.raises(ValueError, match="weights must be non-negative"):
        b_more_positive(m, 1.0, 0.1, weights=-np.ones(m.size))
    with pytest.raises(ValueError, match="times has shape"):
        b_more_positive(m, 1.0, 0.1, times=np.arange(3.0))
    with pytest.raises(ValueError, match="n_bootstrap must be 0 or at least 2"):
        b_more_positive(m, 1.0, 0.1, n_bootstrap=1)


# ------------------------------------------------------------------------------ Weichert


def _catalogue(rng, b, rate, duration, starts, mcs, m0, delta_m, recorded=0.3):
    """Poisson GR events (``rate`` at or above ``m0 - delta_m/2``) over [0, duration):
    complete above the mc of their period, a fraction ``recorded`` of the others kept."""
    n = rng.poisson(rate * duration)
    t = rng.uniform(0.0, duration, n)
    m = simulate_magnitudes(n, b, m0, delta_m, seed=rng)
    mc_t = np.asarray(mcs)[np.searchsorted(starts, t, side="right") - 1]
    keep = (m >= mc_t - delta_m / 2) | (rng.random(n) < recorded)
    return m[keep], t[keep]


def _loglik(beta, m, t, mcs, starts, end, delta_m, k_max=3000):
    """Weichert's multinomial log-likelihood, its bins summed up to ``k_max`` one by one."""
    m0 = min(mcs)
    bins = m0 + delta_m * np.arange(k_max)
    lengths = np.diff(np.append(starts, end))
    T = np.array(
        [sum(L for L, c in zip(lengths, mcs, strict=True) if c <= mk + 1e-9) for mk in bins]
    )
    period = np.searchsorted(starts, t, side="right") - 1
    used = [x for x, p in zip(m, period, strict=True) if p >= 0 and x >= mcs[p] - delta_m / 2]
    log_norm = math.log(
        sum(Tk * math.exp(-beta * (mk - m0)) for Tk, mk in zip(T, bins, strict=True))
    )
    ll = sum(-beta * (x - m0) for x in used) - len(used) * log_norm
    rate = len(used) * sum(math.exp(-beta * (mk - m0)) for mk in bins) / math.exp(log_norm)
    return ll, rate


@pytest.mark.parametrize("b, mc, delta_m", [(1.0, 2.0, 0.1), (0.6, -0.5, 0.2), (1.4, 0.3, 0.05)])
def test_weichert_one_completeness_equals_classic(b, mc, delta_m):
    rng = np.random.default_rng(5)
    m = simulate_magnitudes(3000, b, mc, delta_m, seed=rng)
    t = rng.uniform(10.0, 60.0, m.size)
    classic = b_value(m, mc, delta_m)
    one = b_weichert(m, t, mc, 10.0, delta_m, end_time=60.0)
    assert one.b == pytest.approx(classic.b, rel=1e-12)
    assert one.rate == pytest.approx(m.size / 50.0, rel=1e-12)
    assert one.rate_std == pytest.approx(one.rate / math.sqrt(m.size), rel=1e-12)
    assert one.a == pytest.approx(math.log10(one.rate) + one.b * (mc - delta_m / 2), rel=1e-12)
    # two periods with the same mc are one period: the same estimate
    two = b_weichert(m, t, [mc, mc], [10.0, 35.0], delta_m, end_time=60.0)
    for name in ("b", "std", "rate", "rate_std", "a"):
        assert getattr(two, name) == pytest.approx(getattr(one, name), rel=1e-12), name
    # the Fisher-information error of the geometric law, 1/sqrt(n var_beta(m))
    q = math.exp(-one.beta * delta_m)
    assert one.std_beta == pytest.approx((1 - q) / (delta_m * math.sqrt(m.size * q)), rel=1e-10)
    # and b_value's binned error is that one
    binned = b_value(m, mc, delta_m, std_method="binned")
    assert binned.std == pytest.approx(one.std, rel=1e-10) and binned.std_method == "binned"


@pytest.mark.parametrize(
    "mcs, starts",
    [([2.0, 1.5, 1.0], [0.0, 4.0, 7.0]), ([1.0, 1.8, 1.2], [0.0, 3.0, 6.0])],  # the 2nd: worse
)
def test_weichert_maximises_its_likelihood(mcs, starts):
    rng = np.random.default_rng(6)
    m, t = _catalogue(rng, 1.0, 150.0, 10.0, starts, mcs, 1.0, 0.1)
    fit = b_weichert(m, t, mcs, starts, 0.1, end_time=10.0)
    h = 1e-4
    ll = [_loglik(fit.beta + s * h, m, t, mcs, starts, 10.0, 0.1)[0] for s in (-1, 0, 1)]
    assert (ll[2] - ll[0]) / (2 * h) == pytest.approx(0.0, abs=1e-5 * abs(ll[1]) * h)
    info = -(ll[2] - 2 * ll[1] + ll[0]) / h**2
    assert fit.std_beta == pytest.approx(1 / math.sqrt(info), rel=1e-4)
    assert fit.rate == pytest.approx(_loglik(fit.beta, m, t, mcs, starts, 10.0, 0.1)[1], rel=1e-10)
    # the closed-form tail is the limit of a far truncation
    far = b_weichert(m, t, mcs, starts, 0.1, end_time=10.0, mag_max=1.0 + 0.1 * 2999)
    for name in ("b", "std", "rate", "a"):
        assert getattr(far, name) == pytest.approx(getattr(fit, name), rel=1e-12), name
    # events before the first period and below their period's mc change nothing
    p = int(np.argmax(mcs))
    extra_m = np.concatenate([m, [1.0, 1.1, 3.0], np.full(5, mcs[p] - 0.2)])
    extra_t = np.concatenate([t, [-5.0, -1.0, -2.0], np.full(5, starts[p] + 0.1)])
    same = b_weichert(extra_m, extra_t, mcs, starts, 0.1, end_time=10.0)
    assert (same.b, same.std, same.rate, same.a, same.n) == (fit.b, fit.std, fit.rate, fit.a, fit.n)
    # while events inside the completeness do count
    inside = b_weichert(np.append(m, np.full(8, max(mcs) + 0.5)), np.append(t, np.full(8, 5.0)),
                        mcs, starts, 0.1, end_time=10.0)  # fmt: skip
    assert inside.n == fit.n + 8 and inside.b < fit.b


def test_weichert_recovers_b_and_rate():
    rng = np.random.default_rng(7)
    starts, mcs = [0.0, 4.0, 7.0], [2.0, 1.5, 1.0]
    m, t = _catalogue(rng, 1.0, 3000.0, 10.0, starts, mcs, 1.0, 0.1)
    fit = b_weichert(m, t, mcs, starts, 0.1, end_time=10.0)
    assert abs(fit.b - 1.0) < 4 * fit.std and fit.std < 0.02
    assert abs(fit.rate - 3000.0) < 4 * fit.rate_std
    # a = log10(rate) + b (m0 - delta_m/2): its error at most the sum of the two terms'
    sigma_a = fit.rate_std / fit.rate / LN10 + fit.std * 0.95
    assert abs(fit.a - (math.log10(3000.0) + 0.95)) < 4 * sigma_a
    # the classic estimate on the whole catalogue above the lowest mc is biased
    classic = b_value(m, 1.0, 0.1)
    assert abs(classic.b - 1.0) > 10 * classic.std


def test_weichert_errors_cover_the_spread():
    rng = np.random.default_rng(9)
    starts, mcs = [0.0, 5.0], [1.6, 1.0]
    cover_b = cover_rate = 0
    for _ in range(300):
        m, t = _catalogue(rng, 1.2, 60.0, 10.0, starts, mcs, 1.0, 0.1)
        fit = b_weichert(m, t, mcs, starts, 0.1, end_time=10.0)
        cover_b += abs(fit.b - 1.2) < 2 * fit.std
        cover_rate += abs(fit.rate - 60.0) < 2 * fit.rate_std
    assert 0.91 <= cover_b / 300 <= 0.985
    assert 0.91 <= cover_rate / 300 <= 0.985


def test_weichert_truncated_law():
    rng = np.random.default_rng(10)
    m = simulate_magnitudes(40000, 1.0, 1.0, 0.1, seed=rng)
    m = m[m <= 2.5][:6000]
    t = rng.uniform(0.0, 10.0, m.size)
    truncated = b_weichert(m, t, 1.0, 0.0, 0.1, end_time=10.0, mag_max=2.5)
    untruncated = b_weichert(m, t, 1.0, 0.0, 0.1, end_time=10.0)
    assert abs(truncated.b - 1.0) < 4 * truncated.std
    assert untruncated.b - 1.0 > 4 * untruncated.std
    # every bin up to mag_max is occupied here: the occupied-bin sums are the same
    occupied = b_weichert(m, t, 1.0, 0.0, 0.1, end_time=10.0, empty_bins=False)
    assert occupied.b == pytest.approx(truncated.b, rel=1e-12)
    assert math.isnan(untruncated.mag_max) and truncated.mag_max == 2.5


def test_weichert_errors():
    rng = np.random.default_rng(0)
    m = simulate_magnitudes(300, 1.0, 1.0, 0.1, seed=rng)
    t = rng.uniform(0.0, 10.0, m.size)
    with pytest.raises(ValueError, match="delta_m must be > 0"):
        b_weichert(m, t, 1.0, 0.0, -0.1)
    with pytest.raises(ValueError, match="delta_m must be > 0"):
        b_weichert(m, t, 1.0, 0.0, 0.0)
    with pytest.raises(ValueError, match="at least one finite magnitude"):
        b_weichert([], [], 1.0, 0.0, 0.1)
    with pytest.raises(ValueError, match="at least 2 complete events"):
        b_weichert([], [], 1.0, 0.0, 0.1, end_time=1.0)
    with pytest.raises(ValueError, match="at least 2 complete events"):
        b_weichert(m, t, 1.0, 20.0, 0.1, end_time=30.0)
    with pytest.raises(
        ValueError,
        match=r"period_start must be strictly increasing; "
        r"period_start\[1\]=2.0 follows period_start\[0\]=5.0",
    ):
        b_weichert(m, t, [1.0, 1.5], [5.0, 2.0], 0.1)
    with pytest.raises(ValueError, match="strictly increasing"):
        b_weichert(m, t, [1.0, 1.5], [2.0, 2.0], 0.1)
    with pytest.raises(ValueError, match="one value per completeness period; got 2 and 1"):
        b_weichert(m, t, [1.0, 1.5], [0.0], 0.1)
    with pytest.raises(
        ValueError, match=re.escape("end_time=3.0 must be after the last period_start=5.0")
    ):
        b_weichert(m, t, [1.5, 1.0], [0.0, 5.0], 0.1, end_time=3.0)
    with pytest.raises(ValueError, match=re.escape("end_time=9.0 is before the event")):
        b_weichert(m, t, 1.0, 0.0, 0.1, end_time=9.0)
    with pytest.raises(ValueError, match=re.escape("mc=1.05 is not on the magnitude grid")):
        b_weichert(m, t, [1.5, 1.05], [0.0, 5.0], 0.1)
    with pytest.raises(ValueError, match="not binned"):
        b_weichert(m + 0.03 * (np.arange(m.size) % 2), t, 1.0, 0.0, 0.1)
    with pytest.raises(ValueError, match=re.escape("above mag_max=1.5")):
        b_weichert(m, t, 1.0, 0.0, 0.1, mag_max=1.5)
    with pytest.raises(ValueError, match=re.escape("mag_max=0.5 is below the lowest mc=1.0")):
        b_weichert(m, t, 1.0, 0.0, 0.1, mag_max=0.5)
    with pytest.raises(ValueError, match="times has shape"):
        b_weichert(m, t[:-1], 1.0, 0.0, 0.1)
    with pytest.raises(ValueError, match="lowest summed bin"):
        b_weichert(np.full(5, 1.0), np.arange(5.0), 1.0, 0.0, 0.1)
    with pytest.raises(ValueError, match="highest summed bin"):
        b_weichert(np.full(5, 1.5), np.arange(5.0), 1.0, 0.0, 0.1, mag_max=1.5)
    with pytest.raises(ValueError, match="lowest summed bin"):  # one occupied bin only
        b_weichert(np.full(5, 1.5), np.arange(5.0), 1.0, 0.0, 0.1, empty_bins=False)


# ------------------------------------------------------------------ against SeismoStats


@pytest.fixture
def seismostats():
    return pytest.importorskip("seismostats.analysis")


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


def _data_file(*parts):
    from importlib import resources

    path = resources.files("seismostats").joinpath(*parts)
    if not path.is_file():
        pytest.skip(f"this SeismoStats install does not ship {'/'.join(parts)}")
    return path


def _assert_more_positive_matches(seismostats, m, mc, delta_m, n_boot=20, seed=5, **kwargs):
    ours = b_more_positive(m, mc, delta_m, n_bootstrap=n_boot, seed=seed, **kwargs)
    theirs = seismostats.BMorePositiveBValueEstimator()
    _quiet(theirs.calculate, m, mc=mc, delta_m=delta_m, **kwargs)
    assert ours.b == pytest.approx(theirs.b_value, rel=1e-12), kwargs
    assert ours.n == theirs.n
    their_std = _quiet(theirs._std_bootstrap, n=n_boot, random_state=seed)
    assert ours.std == pytest.approx(their_std, rel=1e-12), kwargs
    return ours


@pytest.mark.parametrize(
    "column, expected, mc, delta_m, dmc",
    [
        ("b_value = 1", 1.03259579513585, 0.0, 0.1, 0.3),
        ("b_value = 1.5", 1.476841984167775, 0.5, 0.01, None),
        ("b_value = 0.5", 0.4869048157602977, 2.0, 0.2, None),
    ],
)
def test_more_positive_matches_seismostats_on_its_data(
    seismostats, column, expected, mc, delta_m, dmc
):
    import pandas as pd

    from labquake.stats import bin_magnitudes

    path = _data_file("analysis", "bvalue", "tests", "data", "simulated_magnitudes.csv")
    raw = pd.read_csv(path)[column].to_numpy(float)
    m = bin_magnitudes(raw, delta_m)
    m = m[m >= mc - delta_m / 2]
    ours = _assert_more_positive_matches(seismostats, m, mc, delta_m, n_boot=10, dmc=dmc)
    assert ours.b == pytest.approx(expected, rel=1e-12)  # the value of SeismoStats' test
    w = np.random.default_rng(1).uniform(0.5, 2.0, m.size)
    _assert_more_positive_matches(seismostats, m, mc, delta_m, n_boot=10, dmc=dmc, weights=w)
    _assert_more_positive_matches(seismostats, BOOT_MAGNITUDES, 1.0, 0.1, n_boot=100, seed=213)


@pytest.mark.parametrize("b, mc, delta_m", [(1.0, 1.0, 0.1), (0.6, -0.5, 0.2), (1.4, 2.0, 0.05)])
def test_more_positive_matches_seismostats_on_synthetic(seismostats, b, mc, delta_m):
    rng = np.random.default_rng(2)
    m = simulate_magnitudes(700, b, mc - 4 * delta_m, delta_m, seed=rng)
    w = rng.uniform(0.5, 2.0, m.size)
    t = rng.permutation(m.size).astype(float)
    for kwargs in (
        {},
        {"weights": w},
        {"times": t},
        {"times": t, "weights": w},
        {"dmc": 2 * delta_m},
        {"dmc": 3 * delta_m, "times": t},
    ):
        _assert_more_positive_matches(seismostats, m, mc, delta_m, **kwargs)
    stai = _stai(m)
    _assert_more_positive_matches(seismostats, stai, mc, delta_m)


def _table_to_periods(table, delta_m):
    """SeismoStats' rows (lower bin edge, first complete year) as labquake periods."""
    table = np.asarray(table, float)
    order = np.argsort(table[:, 1])
    return table[order, 0] + delta_m / 2, table[order, 1]


def _assert_weichert_matches(monkeypatch, magnitudes, years, table, mag_max, last_year=None):
    import seismostats.analysis.bvalue.weichert as sw

    times = np.array([f"{int(y):04d}-06-15" for y in years], dtype="datetime64[D]")

    def seismostats():
        return _quiet(sw.estimate_b_weichert, magnitudes, times, np.asarray(table, float),
                      mag_max, last_year=last_year, delta_m=0.1)  # fmt: skip

    theirs = seismostats()
    mcs, starts = _table_to_periods(table, 0.1)
    ours = b_weichert(
        magnitudes, np.asarray(years, float), mcs, starts, 0.1, end_time=last_year, empty_bins=False
    )
    values = (ours.b, ours.std, ours.rate, ours.rate_std, ours.a)
    # SeismoStats stops its Nelder-Mead search at 1e5 machine epsilons of beta ...
    np.testing.assert_allclose(values, np.array(theirs, float), rtol=1e-9)
    # ... our beta solves its equation to rounding ...
    years_int = times.astype("datetime64[Y]").astype(int) + 1970
    end = last_year if last_year else years_int.max()
    edges = np.asarray(table, float)[:, 0]
    idx = np.searchsorted(edges, magnitudes)
    start = np.where(idx > 0, np.asarray(table, float)[np.maximum(idx - 1, 0), 1], -1)
    used = (start > 0) & (years_int >= start)
    k = np.round((magnitudes[used] - edges[0] - 0.05) / 0.1).astype(int)
    frame = {"mag_left_edge": [], "completeness_start": [], "num": []}
    for kk in np.unique(k):
        frame["mag_left_edge"].append(edges[0] + 0.1 * kk)
        frame["completeness_start"].append(start[used][k == kk][0])
        frame["num"].append(int((k == kk).sum()))
    import pandas as pd

    residual = sw._weichert_objective_function(ours.beta, end, pd.DataFrame(frame), 0.1)
    assert abs(residual) < 1e-13
    # ... and given our beta, its b, errors, rate and a-value are ours to rounding
    fake = types.SimpleNamespace(x=np.array([ours.beta]))
    monkeypatch.setattr(sw, "minimize", lambda *args, **kwargs: fake)
    given = seismostats()
    np.testing.assert_allclose(values, np.array(given, float), rtol=1e-12)
    monkeypatch.undo()
    return ours


def test_weichert_matches_seismostats_on_its_test_catalogue(seismostats, monkeypatch):
    try:
        from seismostats.analysis.bvalue.tests.test_period_mc import (
            _create_test_catalog_poisson,
        )
    except ImportError:
        pytest.skip("this SeismoStats install does not ship its Weichert test catalogue")
    state = np.random.get_state()  # noqa: NPY002
    try:
        np.random.seed(3)  # noqa: NPY002 -- its generator draws from numpy's global state
        mags, times = _create_test_catalog_poisson(7, 1)
    finally:
        np.random.set_state(state)  # noqa: NPY002
    years = times.astype("datetime64[Y]").astype(int) + 1970
    table = [[3.95, 1940], [4.95, 1880], [5.95, 1500], [6.95, 1000]]
    ours = _assert_weichert_matches(monkeypatch, mags, years, table, 7.95, last_year=2000)
    assert abs(ours.b - 1.0) < 4 * ours.std and abs(ours.a - 7.0) < 0.05
    # its catalogue stops at 7.95: every bin up to there is occupied, so Weichert's
    # truncated sums are the same, while the untruncated law is biased
    mcs, starts = _table_to_periods(table, 0.1)
    truncated = b_weichert(mags, years, mcs, starts, 0.1, end_time=2000, mag_max=7.9)
    assert truncated.b == pytest.approx(ours.b, rel=1e-12)
    untruncated = b_weichert(mags, years, mcs, starts, 0.1, end_time=2000)
    assert untruncated.b - ours.b > 2 * ours.std


def test_weichert_matches_seismostats_on_the_sera_catalogue(seismostats, monkeypatch):
    import pandas as pd

    sera = pd.read_csv(_data_file("catalogs", "tests", "data", "sera_hist.csv"))
    mags, years = sera["magnitude"].to_numpy(float), sera["year"].to_numpy(int)
    table = [[4.45, 1880], [5.45, 1780], [6.45, 1600], [6.95, 1100]]
    ours = _assert_weichert_matches(monkeypatch, mags, years, table, 8.0)
    assert 0.3 < ours.b < 1.5
    _assert_weichert_matches(monkeypatch, mags, years, table, 8.0, last_year=1950)
