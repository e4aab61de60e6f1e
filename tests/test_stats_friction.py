"""Apparent and fault friction, and the stress-ratio correlation length."""

import math

import numpy as np
import pytest
import xarray as xr

from labquake.stats import (
    correlation_length,
    fault_stresses,
    friction_apparent,
    friction_fault,
    friction_summary,
    stress_ratio_autocorrelation,
)


def test_apparent_friction_against_the_stress_tensor():
    rng = np.random.default_rng(1)
    s3 = rng.uniform(40e6, 200e6, 50)
    s1 = s3 + rng.uniform(0, 300e6, 50)
    for theta in (45.0, 60.0, 30.0):
        t = math.radians(theta)
        normal = np.array([-math.sin(t), math.cos(t)])  # plane at theta to the horizontal
        mu = []
        for a, b in zip(s1, s3, strict=True):
            traction = np.diag([b, a]) @ normal  # sigma3 horizontal, sigma1 vertical
            sn = traction @ normal
            mu.append(np.linalg.norm(traction - sn * normal) / sn)
        assert np.allclose(friction_apparent(s1, s3, theta), mu, rtol=1e-12)
    sn, tau = fault_stresses(100e6, 40e6)
    assert (sn, tau) == pytest.approx((55e6, 30e6 * math.sin(math.radians(120))), rel=1e-14)
    assert np.isnan(friction_apparent([np.nan, 1e8], [4e7, 4e7])[0])


def test_fault_friction_tributary_weights():
    x = np.array([0.0, 1e-3, 3e-3, 3.5e-3, 6e-3])
    rng = np.random.default_rng(2)
    tau = rng.uniform(10e6, 30e6, (4, x.size))
    sig = rng.uniform(80e6, 120e6, (4, x.size))
    w = [(x[1] - x[0]) / 2] + [(x[i + 1] - x[i - 1]) / 2 for i in range(1, 4)] + [(x[4] - x[3]) / 2]
    slow = [sum(tau[k] * w) / sum(sig[k] * w) for k in range(4)]
    assert np.allclose(friction_fault(tau, sig, x), slow, rtol=1e-13)
    # without positions: a uniform grid, whatever its spacing (tributary weights ½, 1, …, ½)
    n = tau.shape[-1]
    assert friction_fault(tau[0], sig[0]) == pytest.approx(
        friction_fault(tau[0], sig[0], 3.7 * np.arange(n)), rel=1e-14
    )
    wu = np.r_[0.5, np.ones(n - 2), 0.5]
    assert friction_fault(tau[0], sig[0]) == pytest.approx((tau[0] @ wu) / (sig[0] @ wu), 1e-14)
    assert friction_fault([2.0], [4.0]) == 0.5
    # A DataArray with an x coordinate supplies the positions.
    da_tau = xr.DataArray(tau, dims=("time", "x"), coords={"x": x})
    da_sig = xr.DataArray(sig, dims=("time", "x"), coords={"x": x})
    assert np.allclose(friction_fault(da_tau, da_sig), slow, rtol=1e-13)
    # Uniform stresses give tau/sigma exactly; a NaN station drops out of both integrals.
    assert friction_fault(np.full(5, 2e7), np.full(5, 1e8), x) == pytest.approx(0.2, 1e-15)
    tau[0, 2] = np.nan
    w2 = np.array(w)
    w2[2] = 0
    assert friction_fault(tau, sig, x)[0] == pytest.approx(
        np.nansum(tau[0] * w2) / np.sum(sig[0] * w2), 1e-13
    )


def _ar1(n, length, rng):
    phi = math.exp(-1.0 / length)
    e = rng.normal(size=n)
    a = np.empty(n)
    a[0] = e[0]
    for i in range(1, n):
        a[i] = phi * a[i - 1] + math.sqrt(1 - phi * phi) * e[i]
    return a


def test_autocorrelation_against_direct_sums():
    rng = np.random.default_rng(3)
    x = np.arange(300) * 2e-6
    sig = rng.uniform(9e7, 1.1e8, (3, 300))
    tau = sig * (0.25 + 0.05 * rng.normal(size=(3, 300)))
    lags, acf = stress_ratio_autocorrelation(tau, sig, x, max_lag=40)
    for k in range(3):
        r = tau[k] / sig[k]
        a = r - r.mean()
        den = sum(v * v for v in a)
        slow = [sum(a[i] * a[i + h] for i in range(300 - h)) / den for h in range(41)]
        assert np.allclose(acf[k], slow, rtol=1e-12, atol=1e-14)
    assert np.allclose(lags, 2e-6 * np.arange(41))


@pytest.mark.parametrize("length", [5.0, 20.0])
def test_correlation_length_of_an_exponential_field(length):
    """AR(1) anomalies have C(h) = exp(-h/L): the 1/e lag is L stations."""
    rng = np.random.default_rng(4)
    n, rows, dx = 20000, 12, 5e-6
    a = np.array([_ar1(n, length, rng) for _ in range(rows)])
    sig = np.full((rows, n), 1e8)
    tau = sig * (0.3 + 0.02 * a)
    x = dx * np.arange(n)
    ell = correlation_length(tau, sig, x)
    # Each row errs by about 0.09 L; the mean of 12 by 0.03 L.
    assert abs(ell.mean() / (length * dx) - 1) < 0.08
    integral = correlation_length(tau, sig, x, method="integral")
    # Discrete integral scale of phi^h: 1/(1 - phi) - 1/2 = L + O(1/L) stations.
    expected = 1 / (1 - math.exp(-1 / length)) - 0.5
    assert abs(integral.mean() / (expected * dx) - 1) < 0.12


def test_linear_detrend_removes_a_trend_exactly():
    rng = np.random.default_rng(5)
    n = 2000
    x = 1e-5 * np.arange(n)
    sig = np.full(n, 1e8)
    a = _ar1(n, 10.0, rng)
    plain = correlation_length(sig * (0.3 + 0.02 * a), sig, x, detrend="linear")
    trended = correlation_length(sig * (0.3 + 0.02 * a + 50.0 * x), sig, x, detrend="linear")
    assert trended == pytest.approx(plain, rel=1e-10)
    assert correlation_length(sig * (0.3 + 0.02 * a + 50.0 * x), sig, x) > 5 * plain


def test_friction_errors():
    with pytest.raises(ValueError, match="must be compressive"):
        friction_apparent(-1e8, -2e8)
    with pytest.raises(ValueError, match=r"theta_deg is 120\.0; expected .* in degrees, 0 to 90"):
        friction_apparent(1e8, 4e7, 120.0)
    with pytest.raises(ValueError, match=r"theta_deg is -30\.0"):
        fault_stresses(1e8, 4e7, -30.0)
    with pytest.raises(ValueError, match="expected equal"):
        friction_fault(np.ones(3), np.ones(4))
    with pytest.raises(ValueError, match="x has 2 stations"):
        friction_fault(np.ones(3), np.ones(3), x=[0.0, 1.0])
    with pytest.raises(ValueError, match="uniformly spaced"):
        correlation_length(np.ones(4), np.ones(4), [0.0, 1.0, 3.0, 4.0])
    with pytest.raises(ValueError, match=r"x \(station positions"):
        correlation_length(np.ones(4), np.ones(4), None)


def test_an_angle_in_radians_or_stresses_in_two_units_are_questioned():
    """pi/3 given for 60 degrees, sigma1 in Pa beside sigma3 in MPa: warned, pointing at
    the caller's line; DataArrays whose units differ: refused. A press's real ratios (a
    hundred) and angles (30 degrees) pass silently."""
    import warnings

    import xarray as xr

    with pytest.warns(UserWarning, match=r"radians \(60 degrees\)") as rec:
        friction_apparent(1e8, 4e7, math.pi / 3)
    assert rec[0].filename == __file__
    with pytest.warns(UserWarning, match="a factor 3.75e\\+06 apart") as rec:
        fault_stresses(150e6, 40.0)
    assert rec[0].filename == __file__
    with pytest.warns(UserWarning, match="same unit"):
        friction_apparent([150.0, 160.0], [40e6, 40e6])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert friction_apparent(200e6, 2e6, 30.0) > 0  # (sigma1 / sigma3 = 100)
        assert friction_apparent(np.array([np.nan, 1e8]), 0.0)[1] > 0  # (unconfined)
    s1 = xr.DataArray([150.0], attrs={"units": "MPa"})
    s3 = xr.DataArray([40e6], attrs={"units": "Pa"})
    with pytest.raises(ValueError, match="sigma1 is in 'MPa' and sigma3 in 'Pa'"):
        friction_apparent(s1, s3)


def test_fault_friction_refuses_stresses_in_two_units():
    """30 MPa of shear over 50e6 Pa of normal stress was a friction of 6e-7."""
    tau = xr.DataArray(np.full(5, 30.0), dims="x", coords={"x": np.arange(5) * 1e-4},
                       attrs={"units": "MPa"})  # fmt: skip
    sig = xr.DataArray(np.full(5, 50e6), dims="x", coords={"x": np.arange(5) * 1e-4},
                       attrs={"units": "Pa"})  # fmt: skip
    with pytest.raises(ValueError, match=r"shear_stress is in 'MPa' and normal_stress in 'Pa'"):
        friction_fault(tau, sig)
    tau = tau.copy(data=tau.values * 1e6)
    tau.attrs["units"] = "Pa"
    assert friction_fault(tau, sig) == pytest.approx(0.6, rel=1e-12)


@pytest.mark.parametrize("row", [20, 300])
def test_a_missing_friction_row_changes_neither_the_peak_nor_the_range(row):
    """A NaN row during the elastic rise carried into every later maximum, so no drop was
    found and the strain of the NaN row came back as the peak's; after the peak it made
    the stick-slip range NaN.  The row is left out instead."""
    n = 400
    eps = np.linspace(0, 4e-3, n)
    mu = np.minimum(eps / 1e-3 * 0.6, 0.6)
    mu[150:] = 0.45 + 0.1 * (np.arange(n - 150) % 50) / 50

    def history(m):
        return xr.Dataset({"stage": ("time", np.ones(n)), "friction_fault": ("time", m),
                           "axial_strain": ("time", eps)},
                          coords={"time": np.arange(n) * 1e-6})  # fmt: skip

    peak, strain, (lo, hi) = friction_summary(history(mu))
    holed = mu.copy()
    holed[row] = np.nan
    got = friction_summary(history(holed))
    assert got[0] == peak and got[1] == strain and np.isfinite(got[2]).all()
    assert got[2] == pytest.approx((lo, hi), abs=1e-3)
