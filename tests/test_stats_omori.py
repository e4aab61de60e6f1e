"""Omori–Utsu MLE: likelihood and derivatives against quadrature, coverage, simulation, errors."""

import math

import numpy as np
import pandas as pd
import pytest
from scipy import integrate
from scipy import stats as sps

from labquake.stats import (
    inverse_omori_fit,
    omori_fit,
    omori_loglik,
    omori_rate,
    sequence_times,
    simulate_omori,
)
from labquake.stats.omori import _derivatives


def _quad(f, a, b, c):
    """Integral of f over [a, b], taken in y = ln(s + c) where the integrands are smooth."""
    return integrate.quad(
        lambda y: f(math.exp(y) - c) * math.exp(y),
        math.log(a + c), math.log(b + c), epsabs=0, epsrel=1e-12, limit=500,
    )[0]  # fmt: skip


def _slow(t, S, T, K, c, p):
    """Log-likelihood, score and Hessian written out term by term with quadrature."""
    n = len(t)
    A = _quad(lambda s: (s + c) ** -p, S, T, c)
    A_p = _quad(lambda s: -math.log(s + c) * (s + c) ** -p, S, T, c)
    A_pp = _quad(lambda s: math.log(s + c) ** 2 * (s + c) ** -p, S, T, c)
    A_c = _quad(lambda s: -p * (s + c) ** (-p - 1), S, T, c)
    A_cc = _quad(lambda s: p * (p + 1) * (s + c) ** (-p - 2), S, T, c)
    A_cp = _quad(lambda s: (-1 + p * math.log(s + c)) * (s + c) ** (-p - 1), S, T, c)
    ll = n * math.log(K) - p * math.fsum(math.log(x + c) for x in t) - K * A
    g = [
        n / K - A,
        -p * math.fsum(1 / (x + c) for x in t) - K * A_c,
        -math.fsum(math.log(x + c) for x in t) - K * A_p,
    ]
    h_cc = p * math.fsum(1 / (x + c) ** 2 for x in t) - K * A_cc
    h_cp = -math.fsum(1 / (x + c) for x in t) - K * A_cp
    h = [[-n / K**2, -A_c, -A_p], [-A_c, h_cc, h_cp], [-A_p, h_cp, -K * A_pp]]
    return ll, np.array(g), np.array(h)


@pytest.mark.parametrize(
    "K, c, p, S, T",
    [(50.0, 0.01, 1.1, 0.0, 100.0), (5.0, 1e-3, 0.9, 1.0, 1000.0), (20.0, 0.5, 1.0, 0.0, 50.0)],
)
def test_likelihood_and_derivatives_against_quadrature(K, c, p, S, T):
    t = simulate_omori(K, c, p, S, T, seed=1)
    ll, g, h = _derivatives(t, S, T, K, c, p)
    ll_s, g_s, h_s = _slow(t, S, T, K, c, p)
    assert ll == pytest.approx(ll_s, rel=1e-12)
    assert omori_loglik(t, S, T, K, c, p) == ll
    scale = np.abs(h_s).max()
    assert np.allclose(g, g_s, rtol=1e-10, atol=1e-12 * scale)
    assert np.allclose(h, h_s, rtol=1e-10, atol=1e-12 * scale)


def test_fit_is_a_stationary_point_and_matches_count():
    t = simulate_omori(50.0, 0.01, 1.1, 0.0, 100.0, seed=2)
    fit = omori_fit(t, 0.0, 100.0)
    assert fit.converged
    _, g, h = _slow(t, 0.0, 100.0, fit.K, fit.c, fit.p)
    # Newton step from the fit is negligible against the standard errors.
    step = np.linalg.solve(-h, g)
    assert np.all(np.abs(step) < 1e-6 * np.array([fit.K_err, fit.c_err, fit.p_err]))
    expected = fit.K * _quad(lambda s: (s + fit.c) ** -fit.p, 0.0, 100.0, fit.c)
    assert expected == pytest.approx(fit.n, rel=1e-9)  # the MLE reproduces the count
    assert np.allclose(np.sqrt(np.diag(fit.cov)), [fit.K_err, fit.c_err, fit.p_err])


@pytest.mark.slow
@pytest.mark.parametrize(
    "K, c, p, S, T", [(50.0, 0.01, 1.1, 0.0, 100.0), (10.0, 0.05, 0.8, 0.01, 200.0)]
)
def test_two_sigma_coverage(K, c, p, S, T):
    rng = np.random.default_rng(123)
    reps, hits, at_zero = 300, np.zeros(3), 0
    for _ in range(reps):
        fit = omori_fit(simulate_omori(K, c, p, S, T, seed=rng), S, T)
        # a sample whose likelihood rises all the way to c = 0 is no converged fit
        assert fit.converged or (fit.c_at_boundary and "lower bound" in fit.reason)
        at_zero += fit.c_at_boundary
        hits += np.abs([fit.K - K, fit.c - c, fit.p - p]) < 2 * np.array(
            [fit.K_err, fit.c_err, fit.p_err]
        )
    # 95 % nominal; ~2.5 binomial sd around it (the likelihood is not exactly quadratic in
    # c for a few hundred events, so c is allowed a little lower).
    assert np.all(hits[[0, 2]] / reps >= 0.915), hits / reps
    assert hits[1] / reps >= 0.90, hits / reps
    assert np.all(hits / reps <= 0.99), hits / reps
    assert at_zero / reps < 0.06, at_zero  # 0 and 13 of 300 on these two sets


def test_large_sequence_recovers_truth():
    K, c, p = 200.0, 0.002, 1.2
    fit = omori_fit(simulate_omori(K, c, p, 0.0, 1000.0, seed=5), 0.0, 1000.0)
    assert abs(fit.p - p) < 2 * fit.p_err
    assert abs(fit.c - c) < 2 * fit.c_err
    assert abs(fit.K - K) < 2 * fit.K_err
    assert fit.p_err < 0.03
    assert fit.rate(10.0) == pytest.approx(omori_rate(10.0, fit.K, fit.c, fit.p))


def test_inverse_omori_mirrors_omori():
    tau = simulate_omori(30.0, 1e-4, 0.9, 1e-5, 0.1, seed=3)
    direct = omori_fit(tau, 1e-5, 0.1)
    inverse = inverse_omori_fit(-tau, -0.1, -1e-5)
    assert (inverse.K, inverse.c, inverse.p) == (direct.K, direct.c, direct.p)
    assert (inverse.t_start, inverse.t_end) == (1e-5, 0.1)
    rng = np.random.default_rng(9)
    hits = 0
    for _ in range(100):
        fit = inverse_omori_fit(-simulate_omori(30.0, 1e-4, 0.9, 1e-5, 0.1, seed=rng), -0.1, -1e-5)
        hits += abs(fit.p - 0.9) < 2 * fit.p_err
    assert hits >= 88


def test_simulation_follows_the_law():
    K, c, p, S, T = 40.0, 0.05, 1.3, 0.1, 20.0
    A = (((T + c) ** (1 - p)) - (S + c) ** (1 - p)) / (1 - p)
    counts = [simulate_omori(K, c, p, S, T, seed=s).size for s in range(400)]
    assert abs(np.mean(counts) - K * A) < 3 * math.sqrt(K * A / 400)
    t = np.concatenate([simulate_omori(K, c, p, S, T, seed=s) for s in range(20)])
    assert t.min() >= S and t.max() <= T

    def cdf(x):
        return (((x + c) ** (1 - p)) - (S + c) ** (1 - p)) / (1 - p) / A

    assert sps.kstest(t, cdf).pvalue > 0.01
    # p = 1 exactly takes the logarithmic branch.
    t1 = simulate_omori(K, c, 1.0, S, T, seed=1)
    assert (
        sps.kstest(t1, lambda x: np.log((x + c) / (S + c)) / math.log((T + c) / (S + c))).pvalue
        > 0.01
    )


def test_sequence_times_stack_families():
    events = pd.DataFrame(
        {
            "t_hypo": [0.0, 1.0, 1.5, 3.0, 10.0, 10.2, 12.0],
            "family_id": [0, 0, 0, 0, 1, 1, 1],
            "role": ["foreshock", "mainshock", "aftershock", "aftershock",
                     "mainshock", "aftershock", "aftershock"],
        }
    )  # fmt: skip
    assert np.allclose(sequence_times(events), [0.2, 0.5, 2.0, 2.0])
    assert np.allclose(sequence_times(events, "foreshock"), [-1.0])
    with pytest.raises(ValueError, match="cluster the catalogue first"):
        sequence_times(events.drop(columns="role"))


def test_sequence_times_from_each_family_first_event():
    events = pd.DataFrame(
        {
            "t_hypo": [0.0, 1.0, 1.5, 3.0, 10.0, 10.2, 12.0, 20.0],
            "t_end": [0.5, 1.2, 1.6, 3.1, 10.1, 10.3, 12.1, 20.1],
            "family_id": [0, 0, 0, 0, 1, 1, 1, 2],
            "role": ["foreshock", "mainshock", "aftershock", "aftershock",
                     "mainshock", "aftershock", "aftershock", "isolated"],
        }
    )  # fmt: skip
    # every later member, from the first event (here a foreshock in family 0), its end
    assert np.allclose(sequence_times(events, reference="first"), [0.2, 1.0, 1.5, 2.0, 3.0])
    assert np.allclose(
        sequence_times(events, reference="first", origin="t_end"), [0.1, 0.5, 1.0, 1.9, 2.5]
    )
    assert np.allclose(sequence_times(events, origin="t_end"), [0.1, 0.3, 1.8, 1.9])
    with pytest.raises(ValueError, match="role must be 'aftershock'"):
        sequence_times(events, "foreshock", reference="first")
    with pytest.raises(ValueError, match="reference must be"):
        sequence_times(events, reference="largest")
    with pytest.raises(ValueError, match=r"lacks column\(s\) \['t_end'\]"):
        sequence_times(events.drop(columns="t_end"), origin="t_end")


def test_stacked_synthetic_families_give_back_p():
    # catalog.synthetic.gr_sequence draws every triggered event's delay after the END of its
    # trigger (the family's first event) from Omori c = 2 us, p = 1.1 on [0, 80 us].  The
    # trigger is often not the largest event of its family (offspring magnitudes come from the
    # same GR law), so the stack is taken from each family's first event's end.  Offspring
    # that would overlap another rupture in space-time are redrawn by the generator, which
    # distorts the first rupture durations: the window starts at 2 us, 3x the longest (0.67 us).
    from labquake.catalog.synthetic import gr_sequence, moment_magnitude

    n_stations = 60
    m_min = float(moment_magnitude(5e6 * (6 * 6e-3 / (n_stations - 1)) ** 2 * 4e-3))
    _, truth = gr_sequence(
        300, productivity=3.0, alpha=0.0, m_max=m_min + 0.5, n_stations=n_stations,
        mainshock_interval=1e-6, seed=2,
    )  # fmt: skip
    assert truth["duration"].max() < 0.7e-6
    times = sequence_times(truth.rename(columns={"family": "family_id"}), reference="first",
                           origin="t_end")  # fmt: skip
    fit = omori_fit(times, 2e-6, 80e-6)
    assert fit.converged and fit.n > 600
    assert fit.p_err < 0.15
    assert abs(fit.p - 1.1) <= 2 * fit.p_err, (fit.p, fit.p_err)


def test_window_beyond_the_sequence_is_refused_clearly():
    # events generated on [0, 50] fitted on [1, 80]: the empty end reads as an exponential
    # cut-off, the likelihood grows without bound towards c, p -> infinity; this used to
    # overflow inside scipy ("array must not contain infs or NaNs")
    t = simulate_omori(60.0, 2.0, 1.1, 0.0, 50.0, seed=1)
    with pytest.raises(ValueError, match="no Omori-Utsu maximum in \\[1, 80\\] s"):
        omori_fit(t, 1.0, 80.0)
    fit = omori_fit(t, 1.0, 50.0)  # the window the events were drawn in
    assert abs(fit.p - 1.1) <= 2 * fit.p_err


@pytest.mark.parametrize("t_end", [2e-2, 0.1, 1e3])
def test_a_window_whose_end_is_empty_is_refused_even_where_a_maximum_exists(t_end):
    """A sequence drawn on [0, 10 ms] fitted on a longer window has a maximum that bends p
    up to explain the silent end (p = 1.23, 1.39, 1.52 for a true 1.1, each "converged"):
    under that law the empty end has a chance below 1e-15, and the fit says so."""
    t = simulate_omori(K=50, c=1e-5, p=1.1, t_start=0, t_end=1e-2, seed=1)
    with pytest.raises(ValueError, match=r"no event in \[0\.0099\d*, [\d.e+-]+\] s, the end of "
                       r"the window, .* the window runs past the end of the sequence"):  # fmt: skip
        omori_fit(t, 0.0, t_end)
    fit = omori_fit(t, 0.0, 1e-2)  # the window the events were drawn in
    assert fit.converged and abs(fit.p - 1.1) <= 2 * fit.p_err
    # the foreshock fit, mirrored, refuses a window that starts long before its first event
    with pytest.raises(ValueError, match="runs past the end of the sequence"):
        inverse_omori_fit(-t, -t_end, 0.0)


def test_omori_errors():
    t = simulate_omori(50.0, 0.01, 1.1, 0.0, 100.0, seed=2)
    with pytest.raises(ValueError, match="at least 10 events"):
        omori_fit(t[:5], 0.0, 100.0)
    with pytest.raises(ValueError, match=r"t_end=1\.0 must be > t_start=2\.0"):
        omori_fit(t, 2.0, 1.0)
    with pytest.raises(ValueError, match="t_start must be >= 0"):
        omori_fit(t, -1.0, 1.0)
    with pytest.raises(ValueError, match="t_start < t_end <= 0"):
        inverse_omori_fit(-t, -1.0, 1.0)


def test_degenerate_sample_is_flagged_at_the_boundary():
    # every event at one instant: no Omori decay to fit; the likelihood has no interior
    # maximum (c runs to zero), which the fit must say
    fit = omori_fit(np.full(20, 0.5), 0.0, 1.0)
    assert fit.c_at_boundary and np.isnan(fit.c_err)
    # a genuine Omori sequence is not on the boundary
    good = omori_fit(simulate_omori(50.0, 0.01, 1.1, 0.0, 100.0, seed=3), 0.0, 100.0)
    assert not good.c_at_boundary and np.isfinite(good.c_err)
