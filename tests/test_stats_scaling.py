"""Power-law scaling fits and inter-event statistics against references and known truth."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import optimize, special

from labquake.stats import (
    fit_interevent_gamma,
    fit_power_law,
    interevent_density,
    interevent_times,
    scaling_relations,
)


def _slow_ols(x, y):
    """OLS of log10 y on log10 x via the normal equations and s^2 (X'X)^-1."""
    X = np.column_stack([np.ones(len(x)), np.log10(x)])
    Y = np.log10(y)
    xtx_inv = np.linalg.inv(X.T @ X)
    beta = xtx_inv @ X.T @ Y
    resid = Y - X @ beta
    s2 = resid @ resid / (len(x) - 2)
    return beta, np.sqrt(np.diag(s2 * xtx_inv))


def test_power_law_matches_normal_equations():
    rng = np.random.default_rng(1)
    x = 10 ** rng.uniform(-6, -3, 80)
    y = 3e15 * x**2.5 * 10 ** rng.normal(0, 0.2, x.size)
    fit = fit_power_law(x, y)
    beta, se = _slow_ols(x, y)
    assert fit.exponent == pytest.approx(beta[1], rel=1e-12)
    assert fit.log10_prefactor == pytest.approx(beta[0], rel=1e-12)
    assert fit.exponent_err == pytest.approx(se[1], rel=1e-10)
    assert fit.log10_prefactor_err == pytest.approx(se[0], rel=1e-10)
    assert fit.predict(1e-4) == pytest.approx(10 ** beta[0] * 1e-4 ** beta[1], rel=1e-12)


def test_power_law_coverage_and_fixed_exponent():
    rng = np.random.default_rng(2)
    hits = 0
    for _ in range(300):
        x = 10 ** rng.uniform(0, 3, 30)
        fit = fit_power_law(x, 2.0 * x**1.5 * 10 ** rng.normal(0, 0.3, x.size))
        hits += abs(fit.exponent - 1.5) < 2 * fit.exponent_err
    assert 0.92 <= hits / 300 <= 0.985
    x = 10 ** rng.uniform(0, 3, 40)
    y = 2.0 * x**1.5 * 10 ** rng.normal(0, 0.1, x.size)
    fixed = fit_power_law(x, y, exponent=1.5)
    assert fixed.exponent == 1.5 and fixed.exponent_err == 0.0
    assert fixed.log10_prefactor == pytest.approx(np.mean(np.log10(y) - 1.5 * np.log10(x)), 1e-12)
    assert abs(fixed.log10_prefactor - math.log10(2.0)) < 2 * fixed.log10_prefactor_err


def test_scaling_relations_from_a_catalogue():
    rng = np.random.default_rng(3)
    n = 200
    extent = 10 ** rng.uniform(-4, -2, n)
    duration = extent / 2000.0 * 10 ** rng.normal(0, 0.05, n)
    moment = 1e12 * extent**2 * 10 ** rng.normal(0, 0.1, n)
    stress_drop = 1e6 * np.ones(n) * 10 ** rng.normal(0, 0.1, n)
    truncated = np.zeros(n, bool)
    truncated[:20] = True
    moment[:20] = 1e30  # truncated events are nonsense here and must be left out
    events = pd.DataFrame(
        dict(extent=extent, duration=duration, moment=moment, stress_drop=stress_drop,
             truncated=truncated)
    )  # fmt: skip
    fits = scaling_relations(events)
    assert set(fits) == {"moment_duration", "moment_extent", "stress_drop_moment"}
    assert abs(fits["moment_extent"].exponent - 2.0) < 2.5 * fits["moment_extent"].exponent_err
    assert abs(fits["moment_duration"].exponent - 2.0) < 0.1
    assert abs(fits["stress_drop_moment"].exponent) < 2.5 * fits["stress_drop_moment"].exponent_err
    assert fits["moment_extent"].n == n - 20
    # Missing columns leave their relations out.
    assert set(scaling_relations(events.drop(columns="stress_drop"))) == {
        "moment_duration",
        "moment_extent",
    }


def test_gamma_fit_slow_and_truth():
    rng = np.random.default_rng(4)
    dt = rng.gamma(0.6, 3e-4, 3000)
    fit = fit_interevent_gamma(dt)
    s = math.log(dt.mean()) - np.log(dt).mean()
    k_slow = optimize.brentq(lambda k: math.log(k) - special.digamma(k) - s, 1e-3, 1e3, xtol=1e-15)
    assert fit.shape == pytest.approx(k_slow, rel=1e-12)
    assert fit.scale == pytest.approx(dt.mean() / k_slow, rel=1e-12)
    assert abs(fit.shape - 0.6) < 2 * fit.shape_err
    assert abs(fit.scale - 3e-4) < 2 * fit.scale_err
    poisson = fit_interevent_gamma(interevent_times(np.sort(rng.uniform(0, 1, 3000))))
    assert abs(poisson.shape - 1.0) < 2.5 * poisson.shape_err
    assert poisson.cv == pytest.approx(1.0, abs=0.06)


def test_interevent_density_normalised():
    dt = np.random.default_rng(5).exponential(2.0, 5000)
    centres, density = interevent_density(dt, bins=30)
    edges = np.geomspace((dt / dt.mean()).min(), (dt / dt.mean()).max() * (1 + 1e-12), 31)
    assert np.sum(density * np.diff(edges)) == pytest.approx(1.0, rel=1e-12)
    assert np.allclose(centres, np.sqrt(edges[1:] * edges[:-1]))


def test_scaling_errors():
    with pytest.raises(ValueError, match="at least 3 positive finite pairs"):
        fit_power_law([1.0, 2.0, -1.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="two distinct x"):
        fit_power_law([2.0, 2.0, 2.0], [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="intervals must be > 0"):
        fit_interevent_gamma([1.0, 0.0, 2.0])
    with pytest.raises(ValueError, match="x has shape"):
        fit_power_law([1.0, 2.0, 3.0], [1.0, 2.0])


def test_a_steep_fit_on_a_short_range_predicts_without_overflow():
    # durations one or two output samples long (the S180 sawcut's catalogue): the fitted
    # intercept is far beyond float range, the fit's values over the data are not
    x = np.array([1.5e-7, 1.5e-7, 1.5e-7, 3e-7, 3e-7])
    y = np.array([1e8, 2e8, 1.5e8, 1e40, 3e40])
    fit = fit_power_law(x, y)
    assert fit.log10_prefactor > 400  # 10**that is not a float
    with pytest.raises(OverflowError):
        _ = 10.0**fit.log10_prefactor * x**fit.exponent  # what predict did
    pred = fit.predict(np.array([1.5e-7, 3e-7]))
    assert np.all(np.isfinite(pred))
    np.testing.assert_allclose(np.log10(pred), [np.log10(y[:3]).mean(), np.log10(y[3:]).mean()],
                               rtol=1e-9)  # fmt: skip
    assert fit.prefactor == np.inf


def test_an_infinite_value_is_refused_not_a_relation_silently_lost():
    """One infinite moment among 200 events: the fit refused it and scaling_relations then
    dropped every relation with a moment, saying nothing; it is now named.  NaN is a
    missing value, dropped."""
    rng = np.random.default_rng(3)
    d = 10 ** rng.uniform(-6, -4, 200)
    ev = pd.DataFrame({"duration": d, "extent": 3e3 * d,
                       "moment": 1e12 * d**3 * 10 ** rng.normal(0, 0.1, 200),
                       "stress_drop": np.full(200, 1e6)})  # fmt: skip
    ref = scaling_relations(ev)
    assert "moment_duration" in ref and abs(ref["moment_duration"].exponent - 3) < 0.05
    ev.loc[5, "moment"] = np.nan
    assert scaling_relations(ev)["moment_duration"].n == 199
    ev.loc[5, "moment"] = np.inf
    with pytest.raises(ValueError, match=r"^scaling_relations: column 'moment' is inf at row 5"):
        scaling_relations(ev)
