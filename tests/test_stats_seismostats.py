"""Same input, same numbers as SeismoStats (optional: skipped when it is not installed)."""

import contextlib
import io
import warnings

import numpy as np
import pytest

seismostats = pytest.importorskip("seismostats.analysis")

from labquake.stats import (  # noqa: E402
    b_value,
    mc_b_stability,
    mc_ks_scan,
    mc_maxc,
    simulate_magnitudes,
)


def _quiet(fn, *args, **kwargs):
    with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
        warnings.simplefilter("ignore")
        return fn(*args, **kwargs)


@pytest.mark.parametrize("b, mc, delta_m", [(1.0, 1.0, 0.1), (0.6, -0.5, 0.2), (1.4, 2.0, 0.05)])
def test_b_values_match(b, mc, delta_m):
    rng = np.random.default_rng(1)
    m = simulate_magnitudes(700, b, mc - 4 * delta_m, delta_m, seed=rng)
    w = rng.uniform(0.5, 2.0, m.size)
    t = rng.permutation(m.size).astype(float)
    estimators = {
        "classic": seismostats.ClassicBValueEstimator,
        "utsu": seismostats.UtsuBValueEstimator,
        "positive": seismostats.BPositiveBValueEstimator,
    }
    for method, cls in estimators.items():
        for kwargs in ({}, {"weights": w}):
            ours = b_value(m, mc, delta_m, method, **kwargs)
            theirs = cls()
            _quiet(theirs.calculate, m, mc=mc, delta_m=delta_m, **kwargs)
            assert ours.b == pytest.approx(theirs.b_value, rel=1e-12), (method, kwargs)
            assert ours.std == pytest.approx(theirs.std, rel=1e-12), (method, kwargs)
            assert ours.n == theirs.n
    for dmc in (None, 2 * delta_m):
        ours = b_value(m, mc, delta_m, "positive", times=t, dmc=dmc)
        theirs = seismostats.BPositiveBValueEstimator()
        _quiet(theirs.calculate, m, mc=mc, delta_m=delta_m, times=t, dmc=dmc)
        assert ours.b == pytest.approx(theirs.b_value, rel=1e-12)
        assert ours.std == pytest.approx(theirs.std, rel=1e-12)


def test_completeness_matches():
    rng = np.random.default_rng(2)
    m = simulate_magnitudes(20000, 1.0, 0.0, 0.1, seed=rng)
    m = m[rng.random(m.size) < np.clip((m + 0.05) / 1.0, 0, 1) ** 2]
    assert mc_maxc(m, 0.1) == pytest.approx(_quiet(seismostats.estimate_mc_maxc, m, 0.1)[0])
    theirs, info = _quiet(seismostats.estimate_mc_b_stability, m, 0.1)
    assert mc_b_stability(m, 0.1) == pytest.approx(theirs)
    # KS: the distances are deterministic (p-values are Monte Carlo on both sides).
    _, info = _quiet(seismostats.estimate_mc_ks, m, 0.1, n=500)
    scan = mc_ks_scan(m, 0.1, n_sim=500, stop_when_passed=False, seed=0)
    k = len(info["ks_ds"])
    assert np.allclose(scan.statistic[:k], info["ks_ds"], rtol=1e-12, atol=1e-15)
    assert np.allclose(scan.b_values[:k], info["b_values_tested"], rtol=1e-12)
