"""Completeness magnitude: slow references, calibration of the KS test, known-Mc catalogues."""

import math
from collections import Counter

import numpy as np
import pytest
from scipy import special
from scipy import stats as sps

from labquake.stats import (
    b_value,
    ks_test_gr,
    mc_b_stability,
    mc_b_stability_scan,
    mc_gft,
    mc_gft_scan,
    mc_ks,
    mc_maxc,
    simulate_magnitudes,
)


def incomplete_catalogue(n, b, mc_true, delta_m, seed):
    """GR magnitudes, complete from ``mc_true`` and detected with a normal ramp below it."""
    rng = np.random.default_rng(seed)
    m = simulate_magnitudes(n, b, mc_true - 1.0, delta_m, seed=rng)
    p = np.where(m >= mc_true - delta_m / 2, 1.0, special.ndtr((m - (mc_true - 0.3)) / 0.1))
    return m[rng.random(m.size) < p]


def test_maxc_slow():
    m = incomplete_catalogue(5000, 1.0, 1.5, 0.1, seed=1)
    counts = Counter(np.round(m, 6))
    top = max(counts.values())
    mode = min(k for k, v in counts.items() if v == top)
    assert mc_maxc(m, 0.1) == pytest.approx(mode + 0.2, abs=1e-12)
    assert mc_maxc(m, 0.1, correction=0.0) == pytest.approx(mode, abs=1e-12)
    # A tie goes to the lower bin.
    assert mc_maxc([1.0, 1.0, 1.1, 1.1, 1.2], 0.1, correction=0.0) == 1.0


def _slow_maxc_on_multiples(m, width, correction=0.2):
    """Mode of the histogram with bins centred on multiples of ``width`` (halves up)."""
    counts = Counter(math.floor(x / width + 0.5 + 1e-9) for x in m)
    top = max(counts.values())
    return round(min(k for k, v in counts.items() if v == top) * width + correction, 10)


@pytest.mark.parametrize("width", [0.1, 0.2, 0.25])
def test_maxc_coarse_bins_do_not_move_with_a_small_event(width):
    # Magnitudes binned at 0.01, histogram at a coarser fmd_bin: its bins are centred on
    # multiples of fmd_bin, so dropping the smallest events, or adding one below them all,
    # leaves Mc where it is (bins anchored at the smallest magnitude moved it each time).
    m = np.sort(incomplete_catalogue(6000, 1.0, 1.5, 0.01, seed=4))
    expected = _slow_maxc_on_multiples(m, width)
    found = {
        "as is": mc_maxc(m, 0.01, fmd_bin=width),
        **{f"{k} smallest dropped": mc_maxc(m[k:], 0.01, fmd_bin=width) for k in (1, 2, 3)},
        **{
            f"one at min - {k}*0.01 added": mc_maxc(
                np.append(m, round(m[0] - 0.01 * k, 2)), 0.01, fmd_bin=width
            )
            for k in (1, 2, 3, 7)
        },
    }
    assert all(v == pytest.approx(expected, abs=1e-9) for v in found.values()), (expected, found)
    # fmd_bin equal to the binning is the catalogue's own grid (an offset grid stays put)
    assert mc_maxc(m + 0.005, 0.01, fmd_bin=0.01) == mc_maxc(m + 0.005, 0.01)


def _slow_ks_distance(m, mc, dm, b):
    beta = b * math.log(10)
    sample = [x for x in m if x >= mc - dm / 2]
    top = max(sample)
    worst, k = 0.0, 0
    while mc + k * dm <= top + 1e-9:
        edge = mc + k * dm
        empirical = sum(x <= edge + dm / 2 for x in sample) / len(sample)
        theory = 1 - math.exp(-beta * (k + 1) * dm)
        worst = max(worst, abs(empirical - theory))
        k += 1
    return worst


def test_ks_distance_slow():
    m = simulate_magnitudes(500, 1.0, 1.0, 0.1, seed=3)
    b = b_value(m, 1.0, 0.1).b
    _, d = ks_test_gr(m, 1.0, 0.1, b, n_sim=10, seed=0)
    assert d == pytest.approx(_slow_ks_distance(m, 1.0, 0.1, b), abs=1e-12)


def test_ks_continuous_is_the_exact_kolmogorov_test():
    m = simulate_magnitudes(300, 1.0, 0.5, 0.0, seed=4)
    p, d = ks_test_gr(m, 0.5, 0.0, 1.1)
    ref = sps.kstest(m - 0.5, "expon", args=(0, 1 / (1.1 * math.log(10))))
    assert d == pytest.approx(ref.statistic, abs=1e-12)
    assert p == pytest.approx(ref.pvalue, rel=1e-9)


@pytest.mark.parametrize("refit, b_from, delta_m", [
    (True, "data", 0.1), (False, "data", 0.1),
    # a known b with refit: the observed distance is measured from the sample's own fit as
    # every synthetic one is (measured from the known b instead, 27 % were rejected)
    (True, "truth", 0.1), (True, "truth", 0.0),
])  # fmt: skip
def test_ks_p_values_are_calibrated(refit, b_from, delta_m):
    """Under the null the refit (Lilliefors) p-value is uniform; without refit conservative."""
    rng = np.random.default_rng(7)
    ps = []
    for _ in range(200):
        m = simulate_magnitudes(200, 1.0, 1.0, delta_m, seed=rng)
        b = b_value(m, 1.0, delta_m).b if b_from == "data" else 1.0
        ps.append(ks_test_gr(m, 1.0, delta_m, b, n_sim=500, refit=refit, seed=rng)[0])
    rejected = np.mean(np.asarray(ps) < 0.1)
    if refit:
        assert 0.05 <= rejected <= 0.16  # 0.1 +- 2.5 binomial sd
    else:
        assert rejected <= 0.05  # b estimated from the same data makes the fit look better


def test_ks_rejects_a_wrong_b():
    m = simulate_magnitudes(1000, 1.0, 1.0, 0.1, seed=8)
    p, _ = ks_test_gr(m, 1.0, 0.1, 1.3, n_sim=1000, seed=0)
    assert p < 0.01


def _slow_b_stability(m, dm, mc, steps):
    def b_at(cut):
        return b_value(m, cut, dm)

    here = b_at(mc)
    avg = sum(b_at(round(mc + k * dm, 6)).b for k in range(steps)) / steps
    return abs(avg - here.b) / here.std


def test_b_stability_statistic_slow():
    m = incomplete_catalogue(8000, 1.0, 1.5, 0.1, seed=2)
    scan = mc_b_stability_scan(m, 0.1, stop_when_passed=False)
    for mc, stat in zip(scan.mcs_tested[:8], scan.statistic[:8], strict=True):
        assert stat == pytest.approx(_slow_b_stability(m, 0.1, mc, 5), rel=1e-12)
    first = scan.mcs_tested[np.flatnonzero(scan.statistic <= 1)[0]]
    assert scan.mc == first == mc_b_stability(m, 0.1)


def test_gft_statistic_slow():
    m = incomplete_catalogue(8000, 1.0, 1.5, 0.1, seed=2)
    scan = mc_gft_scan(m, 0.1, stop_when_passed=False)
    for mc, r in list(zip(scan.mcs_tested, scan.statistic, strict=True))[:6]:
        est = b_value(m, mc, 0.1)
        sample = [x for x in m if x >= mc - 0.05]
        top = max(sample)
        num = den = 0.0
        k = 0
        while mc + k * 0.1 <= top + 1e-9:
            observed = sum(x >= mc + k * 0.1 - 0.05 for x in sample)
            num += abs(observed - len(sample) * 10 ** (-est.b * k * 0.1))
            den += observed
            k += 1
        assert r == pytest.approx(1 - num / den, rel=1e-12)


@pytest.mark.parametrize("mc_true, b", [(1.5, 1.0), (0.8, 1.5), (2.0, 0.7)])
def test_known_completeness(mc_true, b):
    found = {"maxc": [], "ks": [], "stability": [], "gft": []}
    for seed in range(4):
        m = incomplete_catalogue(15000, b, mc_true, 0.1, seed)
        found["maxc"].append(mc_maxc(m, 0.1))
        found["ks"].append(mc_ks(m, 0.1, refit=True, n_sim=500, seed=seed))
        found["stability"].append(mc_b_stability(m, 0.1))
        found["gft"].append(mc_gft(m, 0.1, level=0.95))
    for name in ("maxc", "ks", "stability"):
        # These land within two bins of the truth on every catalogue...
        assert np.all(np.abs(np.asarray(found[name]) - mc_true) <= 0.2 + 1e-9), found
    # ...goodness of fit at R = 95 % is known to err low (Woessner & Wiemer 2005): 1-3 bins.
    err = np.asarray(found["gft"]) - mc_true
    assert np.all((err >= -0.3 - 1e-9) & (err <= 0.1 + 1e-9)), found
    # ...and b estimated from the KS completeness is unbiased at the 2-sigma level.
    m = incomplete_catalogue(15000, b, mc_true, 0.1, 99)
    est = b_value(m, mc_ks(m, 0.1, refit=True, n_sim=500, seed=1), 0.1)
    assert abs(est.b - b) < 2.5 * est.std


def test_none_passes_gives_nan():
    m = incomplete_catalogue(3000, 1.0, 1.5, 0.1, seed=5)
    assert math.isnan(mc_ks(m, 0.1, mcs_test=[0.8, 0.9], n_sim=200, seed=0))
    assert math.isnan(mc_gft(m, 0.1, mcs_test=[0.8], level=0.99))


def test_completeness_errors():
    m = simulate_magnitudes(200, 1.0, 1.0, 0.1, seed=1)
    with pytest.raises(ValueError, match="needs explicit mcs_test"):
        mc_ks(m, 0.0)
    with pytest.raises(ValueError, match="not binned"):
        mc_b_stability(m + np.random.default_rng(0).uniform(0, 0.02, m.size), 0.1)
    with pytest.raises(ValueError, match="shorter than stability_range"):
        mc_b_stability([1.0, 1.1, 1.2, 1.0], 0.1)
    with pytest.raises(ValueError, match="method must be one of"):
        mc_b_stability(m, 0.1, method="positive")
    with pytest.raises(ValueError, match="at least 2 finite magnitudes"):
        mc_ks([1.0], 0.1)
    with pytest.raises(ValueError, match="at least one finite magnitude"):
        mc_maxc([np.nan], 0.1)
