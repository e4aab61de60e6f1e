"""Peak strength of a triaxial history and the Mohr-Coulomb envelope of several."""

import math

import numpy as np
import pytest
import xarray as xr

from labquake.stats import mohr_coulomb_fit, peak_strength


def test_the_envelope_of_exact_peaks_gives_back_its_angle_and_cohesion():
    # peaks on tau = c + sigma_n tan(phi), from the principal-stress form of the criterion
    phi, c = math.radians(32.0), 25e6
    k = (1 + math.sin(phi)) / (1 - math.sin(phi))
    ucs = 2 * c * math.cos(phi) / (1 - math.sin(phi))
    s3 = np.array([5e6, 40e6, 120e6, 190e6])
    fit = mohr_coulomb_fit(s3, ucs + k * s3)
    assert fit.friction_angle_deg == pytest.approx(32.0, rel=1e-12)
    assert fit.cohesion == pytest.approx(c, rel=1e-12)
    assert fit.ucs == pytest.approx(ucs, rel=1e-12) and fit.slope == pytest.approx(k, rel=1e-12)
    assert fit.friction_coefficient == pytest.approx(math.tan(phi), rel=1e-12)
    assert fit.n == 4 and fit.rms < 1e-6 * ucs
    # each peak's Mohr circle touches the line: the distance from its centre is its radius
    for a, b in zip(s3, ucs + k * s3, strict=True):
        centre, radius = 0.5 * (a + b), 0.5 * (b - a)
        distance = (c + centre * math.tan(phi)) * math.cos(phi)
        assert distance == pytest.approx(radius, rel=1e-12)


def test_scattered_peaks_are_fitted_by_least_squares_and_nan_pairs_left_out():
    rng = np.random.default_rng(3)
    s3 = np.repeat([10e6, 50e6, 100e6], 20)
    s1 = 80e6 + 3.0 * s3 + rng.normal(0, 2e6, s3.size)
    fit = mohr_coulomb_fit(np.append(s3, np.nan), np.append(s1, 1e9))
    slope, ucs = np.polyfit(s3, s1, 1)
    assert fit.n == s3.size
    assert fit.slope == pytest.approx(slope, rel=1e-9) and fit.ucs == pytest.approx(ucs, rel=1e-9)
    assert fit.rms == pytest.approx(np.std(s1 - (ucs + slope * s3)), rel=1e-9)
    assert fit.friction_angle_deg == pytest.approx(math.degrees(math.asin(0.5)), abs=1.0)


@pytest.mark.parametrize("s3, s1, message", [
    ([40e6, 40e6], [200e6, 210e6], r"two confinements at least; sigma3 = \[40000000.0\]"),
    ([10e6, 50e6], [100e6, 120e6], r"slope k = 0.5 <= 1"),
    ([10e6, 50e6], [100e6], "sigma3 has 2 values and sigma1 1"),
])  # fmt: skip
def test_peaks_without_an_envelope_are_refused(s3, s1, message):
    with pytest.raises(ValueError, match=message):
        mohr_coulomb_fit(s3, s1)


def _history(stage, s1, s3=40e6):
    n = len(stage)
    t = np.arange(n) * 1e-6
    return xr.Dataset({
        "stage": ("time", np.asarray(stage, float)), "sigma1": ("time", np.asarray(s1, float)),
        "sigma3": ("time", np.full(n, s3)), "axial_strain": ("time", t * 1e3),
        "volumetric_strain": ("time", -t * 1e2),
    }, coords={"time": t})  # fmt: skip


def test_the_peak_is_the_axial_stage_s_largest_differential_stress():
    # a larger sigma1 in the isotropic stage (a plate bouncing) is not the sample's peak
    h = _history([0, 0, 1, 1, 1, 1], [400e6, 40e6, 90e6, 210e6, 180e6, 150e6])
    p = peak_strength(h)
    assert p.reached  # (130 MPa after a 170 MPa peak: more than 5 % below it)
    assert p.differential_stress == 170e6 and p.sigma1 == 210e6 and p.sigma3 == 40e6
    assert p.time == 3e-6 and p.axial_strain == h.axial_strain.values[3]
    assert p.volumetric_strain == h.volumetric_strain.values[3]
    # still hardening at the end, or 4 % below the peak only: not reached
    assert not peak_strength(_history([0, 1, 1, 1], [40e6, 90e6, 150e6, 210e6])).reached
    assert not peak_strength(_history([0, 1, 1, 1], [40e6, 90e6, 140e6, 136e6])).reached
    assert peak_strength(_history([0, 1, 1, 1], [40e6, 90e6, 140e6, 136e6]),
                         drop=0.03).reached
    with pytest.raises(ValueError, match="drop is 0; expected a share"):
        peak_strength(h, drop=0)
    with pytest.raises(ValueError, match=r"no row of the axial stage .* among its 2 rows"):
        peak_strength(_history([0, 0], [40e6, 40e6]))
    with pytest.raises(ValueError, match="history has no 'stage'"):
        peak_strength(h.drop_vars("stage"))
