"""Damage and shear thickness, their growth rates and the wear rate, on known profiles."""

import math

import numpy as np
import pytest
import xarray as xr

from labquake.stats import (
    band_width,
    damage_rate,
    damage_thickness,
    linear_growth,
    mature_stage,
    shear_thickness,
    shear_thickness_rate,
    thickness_series,
    wear_rate,
)


def _slow_width(f, z, level):
    total = 0.0
    for i in range(len(z) - 1):
        a, b, dz = f[i], f[i + 1], z[i + 1] - z[i]
        if a > level and b > level:
            total += dz
        elif a > level:
            total += dz * (a - level) / (a - b)
        elif b > level:
            total += dz * (b - level) / (b - a)
    return total


def test_piecewise_linear_profiles_are_exact():
    w = 80e-6
    z = np.array([-200e-6, -w, 0.0, w, 200e-6])
    tri = np.maximum(0.0, 1 - np.abs(z) / w)
    assert damage_thickness(tri, z) == pytest.approx(2 * 0.6 * w, rel=1e-12)
    rng = np.random.default_rng(1)
    zz = np.sort(rng.uniform(-3e-4, 3e-4, 200))
    f = rng.uniform(0, 1, 200)
    assert damage_thickness(f, zz) == pytest.approx(_slow_width(f, zz, 0.4), rel=1e-12)
    assert shear_thickness(f, zz) == pytest.approx(_slow_width(f, zz, 0.2 * f.max()), rel=1e-12)


def paper_profile(z, half_plateau, decay):
    """Central fully damaged layer with Gaussian decays on both sides (paper Fig. 17A)."""
    outside = np.maximum(np.abs(z) - half_plateau, 0.0)
    return np.exp(-(outside**2) / (2 * decay**2))


@pytest.mark.parametrize("half, decay", [(0.0, 30e-6), (40e-6, 20e-6), (60e-6, 50e-6)])
def test_known_thickness_of_smooth_profiles(half, decay):
    z = np.linspace(-400e-6, 400e-6, 1601)  # 0.5 um spacing
    prof = paper_profile(z, half, decay)
    truth = 2 * (half + decay * math.sqrt(2 * math.log(1 / 0.4)))
    # Linear interpolation of a smooth profile errs by O(dz^2 f''/f'): well under 0.1 um.
    assert damage_thickness(prof, z) == pytest.approx(truth, abs=1e-7)
    assert damage_thickness(prof, z, band="central") == pytest.approx(truth, abs=1e-7)
    rate = 3.0 * np.exp(-(z**2) / (2 * decay**2))
    assert shear_thickness(rate, z) == pytest.approx(
        2 * decay * math.sqrt(2 * math.log(5)), abs=1e-7
    )


def test_central_band_ignores_side_damage():
    z = np.linspace(-400e-6, 400e-6, 801)
    prof = paper_profile(z, 40e-6, 20e-6) + 0.6 * np.exp(-((z - 250e-6) ** 2) / (2 * 10e-6**2))
    central = damage_thickness(prof, z, band="central")
    assert central == pytest.approx(2 * (40e-6 + 20e-6 * math.sqrt(2 * math.log(2.5))), abs=2e-7)
    side = 2 * 10e-6 * math.sqrt(2 * math.log(0.6 / 0.4))
    assert damage_thickness(prof, z) == pytest.approx(central + side, abs=5e-7)
    # Several profiles at once give one width each.
    both = damage_thickness(np.vstack([prof, paper_profile(z, 0.0, 30e-6)]), z)
    assert both.shape == (2,) and both[0] == damage_thickness(prof, z)
    assert band_width(np.zeros(801), z, 0.4) == 0.0
    assert shear_thickness(np.zeros(801), z) == 0.0


def _three_stage(x, rate, start, rng, noise):
    """Slow elastic growth, a fast transient, then linear growth at ``rate`` from ``start``."""
    y = np.where(x < 0.6 * start, 2e-4 * x, 0.0)
    y = np.where((x >= 0.6 * start) & (x < start), 1.2e-4 * start + (x - 0.6 * start) * 0.02, y)
    y = np.where(x >= start, 1.2e-4 * start + 0.4 * start * 0.02 + (x - start) * rate, y)
    return y + rng.normal(0, noise, x.size)


def test_mature_stage_detection_and_rate_coverage():
    rng = np.random.default_rng(2)
    x = np.linspace(0, 0.02, 150)
    start = 0.008
    first = int(np.searchsorted(x, start))
    hits = 0
    for _ in range(60):
        y = _three_stage(x, 5e-3, start, rng, noise=0.5e-6)
        fit = linear_growth(x, y)
        assert abs(fit.start - first) <= 2
        hits += abs(fit.rate - 5e-3) < 2 * fit.rate_err
    assert hits >= 52  # 95 % nominal over 60 series
    # A purely linear series is one stage.
    assert mature_stage(x, 1e-5 + 3e-3 * x + rng.normal(0, 1e-7, x.size)) == 0


def _interface(rate_d, rate_s, n=60):
    strain = np.linspace(0, 0.01, n)
    slip = np.linspace(0, 2e-4, n)
    z = np.linspace(-500e-6, 500e-6, 2001)
    half = 20e-6 + rate_d * strain / 2
    decay = 15e-6
    td = 2 * (half + decay * math.sqrt(2 * math.log(2.5)))
    damage = np.array([paper_profile(z, h, decay) for h in half])
    ts = 30e-6 + rate_s * slip
    sigma = ts / (2 * math.sqrt(2 * math.log(5)))
    shear = np.array([100.0 * np.exp(-(z**2) / (2 * s**2)) for s in sigma])
    ds = xr.Dataset(
        {
            "damage_profile": (("snapshot", "z"), damage),
            "shear_rate_profile": (("snapshot", "z"), shear),
            "axial_strain": ("snapshot", strain),
            "mean_slip": ("snapshot", slip),
        },
        coords={"snapshot_time": ("snapshot", np.linspace(0, 5e-3, n)), "z": z},
    )
    return ds, td, ts


def test_series_rates_and_wear_from_an_interface_group():
    ds, td, ts = _interface(rate_d=8e-3, rate_s=0.4)
    series = thickness_series(ds)
    assert list(series.columns) == [
        "snapshot_time", "axial_strain", "mean_slip", "damage_thickness", "shear_thickness",
    ]  # fmt: skip
    assert series.attrs["units"]["damage_thickness"] == "m"
    assert np.allclose(series["damage_thickness"], td, atol=2e-7)
    assert np.allclose(series["shear_thickness"], ts, atol=2e-7)
    d = damage_rate(ds)
    assert d.rate == pytest.approx(8e-3, rel=1e-3) and d.start == 0
    s = shear_thickness_rate(series, window=(5e-5, 2e-4))
    assert s.rate == pytest.approx(0.4, rel=1e-3)
    assert s.x_start >= 5e-5 and s.x_end <= 2e-4
    assert wear_rate(series) == pytest.approx(4e5, rel=1e-3)  # 0.4 m/m = 4e5 um/m
    # A trailing window averages the profiles before the width is measured.
    averaged = thickness_series(ds, shear_window=3)["shear_thickness"].to_numpy()
    rates = ds["shear_rate_profile"].values
    for k in (0, 1, 2, 30):
        mean = rates[max(0, k - 2) : k + 1].mean(axis=0)
        assert averaged[k] == pytest.approx(shear_thickness(mean, ds["z"].values), rel=1e-12)


def test_profile_errors():
    z = np.linspace(-1, 1, 5)
    with pytest.raises(ValueError, match="z has 5 points"):
        damage_thickness(np.ones(4), z)
    with pytest.raises(ValueError, match="strictly increasing"):
        damage_thickness(np.ones(5), z[::-1])
    with pytest.raises(ValueError, match="band must be one of"):
        damage_thickness(np.ones(5), z, band="widest")
    with pytest.raises(ValueError, match="profile must be finite"):
        damage_thickness([0, np.nan, 1, 0, 0], z)
    with pytest.raises(ValueError, match="holds 1 samples"):
        linear_growth(np.arange(10.0), np.arange(10.0), window=(2.5, 3.5))
    with pytest.raises(ValueError, match="neither 'damage_profile' nor"):
        thickness_series(xr.Dataset(coords={"z": z}))


def test_a_saturated_thickness_grows_by_exactly_nothing():
    from labquake.stats.profiles import linear_growth

    x = np.linspace(0.001, 0.012, 12)
    y = np.full(12, 367e-6)  # the damage band fills the layer from the start
    fit = linear_growth(x, y, window=(0.0, 1.0))
    assert fit.rate == 0.0 and fit.rate_err == 0.0 and fit.intercept == 367e-6


@pytest.mark.parametrize("kwargs, message", [
    ({"threshold": -0.1}, r"threshold must be a relative damage in \(0, 1\)"),
    ({"threshold": 1.5}, r"threshold must be a relative damage in \(0, 1\)"),
    ({"percent": True}, r"relative damage from [\d.e-]+ to 90\.0; expected values in \[0, 1\] "
                        r"\(a damage in percent\?"),
])  # fmt: skip
def test_a_damage_threshold_or_profile_out_of_0_1_is_refused(kwargs, message):
    """Either would give the whole domain or nothing (0.0004 m or 0), not an error."""
    z = np.linspace(-2e-4, 2e-4, 41)
    profile = 0.9 * np.exp(-((z / 5e-5) ** 2))
    if kwargs.pop("percent", False):
        profile = 100.0 * profile
    with pytest.raises(ValueError, match=message):
        damage_thickness(profile, z, **kwargs)


@pytest.mark.parametrize("fraction", [2.0, 20.0])
def test_a_shear_fraction_above_one_is_refused(fraction):
    z = np.linspace(-2e-4, 2e-4, 41)
    with pytest.raises(ValueError, match=r"fraction must be a fraction of the maximum shear "
                       r"rate in \(0, 1\]"):  # fmt: skip
        shear_thickness(np.exp(-((z / 5e-5) ** 2)), z, fraction=fraction)


def test_a_window_fits_only_its_samples_where_the_strain_turns_back():
    """A slip unloads the sample: the axial strain turns back, and a later sample lies
    below the window's start.  The window fits only the samples inside it (its docstring),
    not every sample between its first and last: here one sample of the unloading, at
    2.5e-3 with a damage spike, falls between them."""
    x = np.array([0, 1, 2, 3, 4, 5, 2.5, 3, 4, 5, 6, 7]) * 1e-3
    y = 2.0 * x + 1e-5
    y[6] = 50e-5  # (outside the window: must not enter the fit)
    fit = linear_growth(x, y, window=(3e-3, 7e-3))
    assert fit.n == 8 and (fit.start, fit.stop) == (3, 12)
    assert fit.rate == pytest.approx(2.0, rel=1e-12)
    assert (fit.x_start, fit.x_end) == (3e-3, 7e-3)
