"""Binned mixture fit of log10 η: exact where bins hold one value, else within 1e-4 decade.

Tolerance: the binned threshold must agree with the exact fit to 1e-4 decades (0.023 %
in η0).  The sampling error of log10 η0 on these catalogues (bootstrap standard
deviation, docs/families.md) is 0.03 decades at 1e4 links, 0.01 at 1e5 and 0.004 at
1e6, so a binning effect that passes is at most 3 % of the statistical uncertainty.
"""

import numpy as np
import pytest

from labquake.catalog import _eta_threshold as th
from labquake.catalog._eta_threshold import estimate_eta0
from labquake.catalog.cluster import nearest_neighbours
from labquake.catalog.sequences import family_sequence

TOL = 1e-4  # decades, see the module docstring


def bimodal(seed=7):
    rng = np.random.default_rng(seed)
    return np.r_[rng.normal(-2.0, 0.8, 6000), rng.normal(2.0, 0.6, 4000)]


@pytest.fixture(scope="module")
def catalogue_log_eta():
    """log10 η of a clustered synthetic catalogue with about 2.4e4 links."""
    ev = family_sequence(5000, duration=5000 / 150, seed=11)
    parent, eta, _, _ = nearest_neighbours(
        ev["t_hypo"].to_numpy(), ev["x_hypo"].to_numpy(), ev["magnitude"].to_numpy()
    )
    return np.log10(eta[parent >= 0])


def test_binned_em_equals_exact_em_when_every_bin_holds_one_value():
    # values on a dyadic grid, one bin per grid value: the E-step is then exact
    rng = np.random.default_rng(3)
    y = np.round(bimodal(3)[rng.permutation(10000)[:3000]] * 64) / 64 + 1 / 128
    w0, mu0, s0, ll0 = th._em_two_gaussians(y)
    w1, mu1, var1 = th._em_binned_once(y, 1 / 64, 1000, 1e-10)
    s1, ll1 = np.sqrt(var1), th._loglik(y, w1, mu1, var1)
    np.testing.assert_allclose(w1, w0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(mu1, mu0, rtol=0, atol=1e-9)
    np.testing.assert_allclose(s1, s0, rtol=0, atol=1e-9)
    assert ll1 == pytest.approx(ll0, rel=1e-12)


@pytest.mark.parametrize("rule", ["antimode", "bayes"])
@pytest.mark.parametrize("sample", ["bimodal", "catalogue"])
def test_binned_threshold_matches_exact_fit(rule, sample, catalogue_log_eta):
    y = bimodal() if sample == "bimodal" else catalogue_log_eta
    exact = estimate_eta0(y, rule=rule, binned=False)
    fast = estimate_eta0(y, rule=rule, binned=True)
    assert exact["method"] == fast["method"] == "mixture"
    assert fast["log10_eta0"] == pytest.approx(exact["log10_eta0"], abs=TOL)
    np.testing.assert_allclose(fast["weights"], exact["weights"], atol=TOL)
    np.testing.assert_allclose(fast["means"], exact["means"], atol=TOL)
    np.testing.assert_allclose(fast["sigmas"], exact["sigmas"], atol=TOL)
    # the BIC is computed on the samples in both: it differs only through the parameters
    assert fast["bic_mixture"] == pytest.approx(exact["bic_mixture"], rel=1e-8)
    assert fast["bic_single"] == exact["bic_single"]


def test_binned_keeps_the_fallback_decisions():
    rng = np.random.default_rng(8)
    unimodal = rng.normal(1.0, 0.5, 8000)
    # a 1 % bump far out: bimodal by BIC, but its weight is under min_weight
    bump = np.r_[rng.normal(0.0, 1.0, 7920), rng.normal(8.0, 0.3, 80)]
    for y, reason in ((unimodal, "BIC"), (bump, "min_weight")):
        exact = estimate_eta0(y, binned=False, min_weight=0.02)
        fast = estimate_eta0(y, binned=True, min_weight=0.02)
        assert exact["method"] == fast["method"] == "fallback"
        assert reason in fast["reason"] and fast["reason"] == exact["reason"]
        assert (
            fast["log10_eta0"]
            == exact["log10_eta0"]
            == pytest.approx(y.mean() - 2 * y.std(), rel=1e-12)
        )


def test_binning_switches_on_above_exact_max(catalogue_log_eta):
    y = catalogue_log_eta
    assert y.size > th.EXACT_MAX
    assert estimate_eta0(y)["binned"] is True
    small = y[: th.EXACT_MAX]
    auto = estimate_eta0(small)
    assert auto["binned"] is False
    assert auto == estimate_eta0(small, binned=False)  # small samples: the exact fit


def test_bins_refine_to_the_narrower_component():
    """A component 40x narrower than the sample: bins sized on the sample's spread would
    be 1/6 of its width; they are refined until they are 1/256 of it."""
    rng = np.random.default_rng(5)
    y = np.r_[rng.normal(-1.0, 0.05, 15000), rng.normal(2.0, 2.0, 15000)]
    exact = estimate_eta0(y, binned=False)
    fast = estimate_eta0(y, binned=True)
    assert exact["method"] == fast["method"] == "mixture"
    assert fast["log10_eta0"] == pytest.approx(exact["log10_eta0"], abs=1e-6)
    np.testing.assert_allclose(fast["sigmas"], exact["sigmas"], rtol=1e-5)
    # without refinement (bins 1/256 of the sample's sigma) the narrow sigma is off by more
    _, _, var = th._em_binned_once(y, float(np.std(y)) / 256, 1000, 1e-10)
    assert abs(np.sqrt(var[0]) - exact["sigmas"][0]) > 10 * abs(
        fast["sigmas"][0] - exact["sigmas"][0]
    )


def test_bin_moments_are_those_of_the_samples():
    y = bimodal(4)[:2000]
    width = 0.37
    count, mean, dev = th._histogram(y, width)
    idx = np.floor((y - y.min()) / width).astype(int)
    for k, b in enumerate(np.unique(idx)):  # brute force, bin by bin
        members = y[idx == b]
        assert count[k] == members.size
        assert mean[k] == pytest.approx(members.mean(), rel=1e-14)
        assert dev[k] == pytest.approx(((members - members.mean()) ** 2).sum(), rel=1e-9)
    assert count.sum() == y.size
    # one bin holding every sample: both components become the sample's mean and variance,
    # which needs the within-bin spread (the bin mean alone has none)
    _, mu, var = th._em_binned_once(y, 2 * np.ptp(y), 1000, 1e-10)
    np.testing.assert_allclose(mu, y.mean(), rtol=1e-12)
    np.testing.assert_allclose(var, y.var(), rtol=1e-12)
