"""b-value estimators: slow obvious references, known-truth samples, coverage, bad input."""

import math

import numpy as np
import pytest
from scipy import optimize

from labquake.stats import (
    b_value,
    bin_magnitudes,
    fmd,
    mc_maxc,
    shi_bolt_ratio,
    shi_bolt_std,
    simulate_magnitudes,
)

CASES = [(0.5, 1.0, 0.1), (1.0, 1.0, 0.1), (1.5, 1.0, 0.1), (1.0, -0.5, 0.2), (1.0, 2.3, 0.05)]


def _slow_geometric_mle_b(mags, mc, delta_m):
    """Maximise the geometric likelihood of the bin indices by root finding on its score."""
    k = [round((m - mc) / delta_m) for m in mags if m >= mc - delta_m / 2]
    n, s = len(k), float(sum(k))
    # log L(q) = n log(1-q) + s log q; score = -n/(1-q) + s/q.
    q = optimize.brentq(lambda q: -n / (1 - q) + s / q, 1e-15, 1 - 1e-15, xtol=1e-300, rtol=1e-15)
    return -math.log(q) / delta_m / math.log(10)


def _slow_shi_bolt(sample, b):
    n = len(sample)
    mean = sum(sample) / n
    var = sum((m - mean) ** 2 for m in sample) / n
    return math.log(10) * b * b * math.sqrt(var) / math.sqrt(n - 1)


@pytest.mark.parametrize("b, mc, delta_m", CASES)
def test_classic_is_the_geometric_mle(b, mc, delta_m):
    m = simulate_magnitudes(800, b, mc, delta_m, seed=11)
    est = b_value(m, mc, delta_m)
    assert est.b == pytest.approx(_slow_geometric_mle_b(m, mc, delta_m), rel=1e-12)
    used = [x for x in m if x >= mc - delta_m / 2]
    assert est.n == len(used)
    assert est.std == pytest.approx(_slow_shi_bolt(used, est.b), rel=1e-12)


def test_continuous_classic_and_utsu_slow():
    m = simulate_magnitudes(500, 1.2, 0.7, 0.0, seed=3)
    mean_excess = sum(x - 0.7 for x in m) / len(m)
    expected = 1 / (mean_excess * math.log(10))
    assert b_value(m, 0.7, 0.0).b == pytest.approx(expected, rel=1e-12)
    assert b_value(m, 0.7, 0.0, "utsu").b == pytest.approx(expected, rel=1e-12)


def test_utsu_slow_and_asymptotic_bias():
    b, mc, dm = 1.5, 1.0, 0.2
    m = simulate_magnitudes(200_000, b, mc, dm, seed=5)
    est = b_value(m, mc, dm, "utsu")
    slow = 1 / (math.log(10) * (math.fsum(m) / len(m) - (mc - dm / 2)))
    assert est.b == pytest.approx(slow, rel=1e-12)
    # Utsu is an approximation for binned data: its limit is 1/(E[m] - mc + dm/2), with the
    # geometric mean excess E[m] - mc = dm q / (1 - q), q = 10**(-b dm).
    q = 10 ** (-b * dm)
    limit = 1 / (math.log(10) * (dm * q / (1 - q) + dm / 2))
    assert abs(est.b - limit) < 3 * est.std
    assert abs(limit - b) > 10 * est.std  # so the test tells the two apart


def _slow_positive(m, delta_m, dmc):
    diffs = []
    for i in range(1, len(m)):
        d = m[i] - m[i - 1]
        if d >= dmc - delta_m / 2:
            diffs.append(round(d / delta_m) * delta_m)
    mean = sum(diffs) / len(diffs)
    return math.log(1 + delta_m / (mean - dmc)) / delta_m / math.log(10), diffs


@pytest.mark.parametrize("dmc", [None, 0.2, 0.0])
def test_positive_slow(dmc):
    m = simulate_magnitudes(600, 1.0, 1.0, 0.1, seed=7)
    est = b_value(m, 1.0, 0.1, "positive", dmc=dmc)
    expected, diffs = _slow_positive(list(m), 0.1, 0.1 if dmc is None else dmc)
    assert est.b == pytest.approx(expected, rel=1e-12)
    assert est.n == len(diffs)
    assert est.std == pytest.approx(_slow_shi_bolt(diffs, est.b), rel=1e-12)


def test_positive_orders_by_times_and_drops_incomplete_first():
    m = simulate_magnitudes(300, 1.0, 1.0, 0.1, seed=8)
    times = np.random.default_rng(0).permutation(m.size).astype(float)
    shuffled = np.empty_like(m)
    shuffled[np.argsort(times)] = m  # m is in time order once sorted by times
    ordered = b_value(m, 1.0, 0.1, "positive")
    assert b_value(shuffled, 1.0, 0.1, "positive", times=times).b == pytest.approx(ordered.b, 1e-14)
    # Events below mc are removed before differencing, as in SeismoStats.
    low = np.insert(m, [10, 50, 90], 0.5)
    assert b_value(low, 1.0, 0.1, "positive").b == ordered.b


@pytest.mark.parametrize("method", ["classic", "positive"])
@pytest.mark.parametrize("b, mc, delta_m", [(0.5, 1.0, 0.1), (1.0, 0.0, 0.2), (1.5, 2.0, 0.1)])
def test_coverage_of_two_sigma(method, b, mc, delta_m):
    rng = np.random.default_rng(2024)
    hits, values = 0, []
    reps = 200
    for _ in range(reps):
        est = b_value(simulate_magnitudes(400, b, mc, delta_m, seed=rng), mc, delta_m, method)
        hits += abs(est.b - b) < 2 * est.std
        values.append(est.b)
    # 95 % expected; the bounds are about 2.5 binomial standard deviations.
    assert 0.91 <= hits / reps <= 0.99
    values = np.asarray(values)
    assert abs(values.mean() - b) < 3 * values.std() / math.sqrt(reps) + 0.01 * b


def test_weights_are_frequency_weights():
    m = simulate_magnitudes(300, 1.0, 1.0, 0.1, seed=2)
    w = np.random.default_rng(1).integers(1, 4, m.size)
    weighted = b_value(m, 1.0, 0.1, weights=w)
    repeated = b_value(np.repeat(m, w), 1.0, 0.1)
    assert weighted.b == pytest.approx(repeated.b, rel=1e-12)
    assert weighted.std == pytest.approx(repeated.std, rel=1e-12)
    assert shi_bolt_std(m, weighted.b, w) == pytest.approx(repeated.std, rel=1e-12)


def test_magnitudes_below_completeness_are_ignored():
    m = simulate_magnitudes(300, 1.0, 1.0, 0.1, seed=4)
    base = b_value(m, 1.0, 0.1)
    extra = b_value(np.concatenate([m, [0.9, 0.5, np.nan]]), 1.0, 0.1)
    assert (extra.b, extra.std, extra.n) == (base.b, base.std, base.n)


def test_bootstrap_agrees_with_shi_bolt():
    m = simulate_magnitudes(2000, 1.0, 1.0, 0.1, seed=6)
    est = b_value(m, 1.0, 0.1, n_bootstrap=2000, seed=1)
    assert est.std_bootstrap == pytest.approx(est.std, rel=0.1)
    again = b_value(m, 1.0, 0.1, n_bootstrap=2000, seed=1)
    assert again.std_bootstrap == est.std_bootstrap
    assert math.isnan(b_value(m, 1.0, 0.1).std_bootstrap)


def test_grid_offset_and_beta():
    m = simulate_magnitudes(500, 1.0, 1.05, 0.1, seed=9)  # grid x.x5
    est = b_value(m, 1.05, 0.1)
    assert est.beta == pytest.approx(est.b * math.log(10))
    assert est.b == pytest.approx(_slow_geometric_mle_b(m, 1.05, 0.1), rel=1e-12)


def test_fmd_and_binning_slow():
    m = simulate_magnitudes(400, 1.0, 0.5, 0.1, seed=10)
    dist = fmd(m, 0.1)
    for centre, count, cum in zip(dist.bins, dist.counts, dist.cumulative, strict=True):
        assert count == sum(abs(x - centre) < 0.05 for x in m)
        assert cum == sum(x > centre - 0.05 for x in m)
    assert dist.counts.sum() == m.size
    k = (m - 0.5) / 0.1
    assert np.max(np.abs(k - np.round(k))) < 1e-9
    assert np.array_equal(bin_magnitudes([1.04, 1.05, 1.149], 0.1), [1.0, 1.1, 1.1])
    assert bin_magnitudes(2.26, 0.1) == 2.3
    # origin=0: coarse bins centred on multiples of the width, whatever the smallest event
    coarse = fmd([0.93, 1.04, 1.05, 1.17, 1.26], 0.2, origin=0.0)
    assert np.allclose(coarse.bins, [1.0, 1.2]) and list(coarse.counts) == [3, 2]
    assert np.allclose(fmd([0.93, 1.04, 1.05, 1.17, 1.26], 0.2).bins, [0.93, 1.13, 1.33])


def test_fmd_weights_follow_their_magnitudes_past_a_nan():
    """The NaN magnitudes were dropped and their weights not: numpy's length error."""
    dist = fmd([1.0, np.nan, 1.1, 1.1], 0.1, weights=[1.0, 2.0, 3.0, 0.5])
    assert np.allclose(dist.bins, [1.0, 1.1]) and np.allclose(dist.counts, [1.0, 3.5])
    assert np.allclose(dist.cumulative, [4.5, 3.5])
    with pytest.raises(ValueError, match=r"^fmd: weights has 2 values for 3 magnitudes"):
        fmd([1.0, 1.1, 1.2], 0.1, weights=[1.0, 2.0])


def test_errors_are_clear():
    m = simulate_magnitudes(100, 1.0, 1.0, 0.1, seed=1)
    with pytest.raises(ValueError, match="not binned"):
        b_value(m + np.random.default_rng(0).uniform(0, 0.01, m.size), 1.0, 0.1)
    with pytest.raises(ValueError, match=r"mc=1\.05 is not on the magnitude grid"):
        b_value(m, 1.05, 0.1)
    with pytest.raises(ValueError, match="at least 2 magnitudes"):
        b_value([1.0, 1.3], 1.2, 0.1)
    with pytest.raises(ValueError, match="lowest bin"):
        b_value([1.0, 1.0, 1.0, 0.5], 1.0, 0.1)
    with pytest.raises(ValueError, match="method must be one of"):
        b_value(m, 1.0, 0.1, "weichert")
    with pytest.raises(ValueError, match="only used by method='positive'"):
        b_value(m, 1.0, 0.1, dmc=0.2)
    with pytest.raises(ValueError, match="weights must be non-negative"):
        b_value(m, 1.0, 0.1, weights=-np.ones(m.size))
    with pytest.raises(ValueError, match="weights has shape"):
        b_value(m, 1.0, 0.1, weights=np.ones(3))
    with pytest.raises(ValueError, match=r"dmc=0\.15 must be a multiple"):
        b_value(m, 1.0, 0.1, "positive", dmc=0.15)
    with pytest.raises(ValueError, match="delta_m must be >= 0"):
        b_value(m, 1.0, -0.1)
    with pytest.raises(ValueError, match="magnitudes must be finite"):
        b_value([1.0, np.inf], 1.0, 0.1)


def test_float32_binned_magnitudes_stay_on_their_grid():
    m = simulate_magnitudes(500, 1.0, 1.0, 0.1, seed=4)
    m64 = b_value(m, 1.0, 0.1)
    m32 = b_value(m.astype(np.float32), 1.0, 0.1)
    assert m32.b == pytest.approx(m64.b, rel=1e-12) and m32.n == m64.n
    assert mc_maxc(m.astype(np.float32), 0.1) == pytest.approx(mc_maxc(m, 0.1), abs=1e-12)


def test_the_binned_error_covers_coarse_bins_where_shi_bolt_does_not():
    """b = 1.5 in bins of 0.5: Shi & Bolt's error, for continuous magnitudes, is 21 % below
    the binned law's (shi_bolt_ratio), and its ±2σ interval covers the truth 88 % of the
    time; the binned law's (std_method="binned") covers it 95 % of the time.  1000
    catalogues of 2000 events: the binomial sd of a 95 % coverage is 0.7 %."""
    b, mc, dm, n = 1.5, 1.0, 0.5, 2000
    rng = np.random.default_rng(11)
    hit = {"binned": 0, "shi_bolt": 0}
    for _ in range(1000):
        m = simulate_magnitudes(n, b, mc, dm, seed=rng)
        fit = b_value(m, mc, dm, std_method="binned")
        hit["binned"] += abs(fit.b - b) <= 2 * fit.std
        with pytest.warns(UserWarning, match=r"Shi & Bolt's error .* is \d+% below the binned"):
            sb = b_value(m, mc, dm)
        assert sb.b == fit.b and sb.std_method == "shi_bolt"
        hit["shi_bolt"] += abs(sb.b - b) <= 2 * sb.std
    assert 0.935 <= hit["binned"] / 1000 <= 0.965
    assert hit["shi_bolt"] / 1000 < 0.91
    assert shi_bolt_ratio(b, dm) == pytest.approx(0.7846, abs=1e-4)
    assert shi_bolt_ratio(1.0, 0.1) > 0.99 and shi_bolt_ratio(1.0, 0.0) == 1.0
    # fine bins: the two errors agree to under 1 % in the limit, and Shi & Bolt's stays
    # the default (SeismoStats' convention) without a warning (the suite makes one an
    # error); on one sample they differ by the spread's own noise, ~3 % at n = 2000
    m = simulate_magnitudes(n, 1.0, mc, 0.1, seed=rng)
    a, c = b_value(m, mc, 0.1), b_value(m, mc, 0.1, std_method="binned")
    assert a.std == pytest.approx(c.std, rel=0.1)
    # continuous magnitudes: Aki's b / sqrt(n)
    m = simulate_magnitudes(n, 1.0, mc, 0.0, seed=rng)
    c = b_value(m, mc, 0.0, std_method="binned")
    assert c.std == pytest.approx(c.b / math.sqrt(n), rel=1e-12)
    with pytest.raises(ValueError, match="std_method='binned' is the error of the maximum"):
        b_value(m, mc, 0.0, "utsu", std_method="binned")
    with pytest.raises(ValueError, match="std_method must be one of"):
        b_value(m, mc, 0.0, std_method="aki")


@pytest.mark.parametrize("method", ["classic", "utsu"])
def test_every_event_in_the_lowest_bin_has_no_b_value_whatever_the_method(method):
    """Utsu's formula gives 2 / (delta_m ln 10) = 8.69 there, with a zero error: the bin
    width's number, not the catalogue's."""
    with pytest.raises(ValueError, match="all 50 magnitudes are in the lowest bin"):
        b_value(np.full(50, 1.0), 1.0, 0.1, method)


def test_weights_that_sum_to_zero_are_refused_in_one_line():
    m = simulate_magnitudes(100, 1.0, 1.0, 0.1, seed=1)
    for call in (lambda: b_value(m, 1.0, 0.1, weights=np.zeros(100)),
                 lambda: b_value(m, 1.0, 0.1, "positive", weights=np.zeros(100)),
                 lambda: shi_bolt_std(m, 1.0, np.zeros(100))):  # fmt: skip
        with pytest.raises(ValueError, match=r"used sum to 0\.0; expected a positive total"):
            call()
