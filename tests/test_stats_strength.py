"""Peak strength of a triaxial history and the Mohr-Coulomb envelope of several."""

import math

import numpy as np
import pytest
import xarray as xr

from labquake.stats import (
    damage_localization,
    dilatancy,
    initial_modulus,
    mohr_coulomb_fit,
    peak_strength,
)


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


def _curve(e1, q, ev=None, stage=None, s3=40e6):
    e1 = np.asarray(e1, float)
    stage = np.ones(e1.size) if stage is None else np.asarray(stage, float)
    data = {"stage": ("time", stage), "sigma3": ("time", np.full(e1.size, s3)),
            "sigma1": ("time", s3 + np.asarray(q, float)), "axial_strain": ("time", e1)}
    if ev is not None:
        data["volumetric_strain"] = ("time", np.asarray(ev, float))
    return xr.Dataset(data, coords={"time": np.arange(e1.size) * 1e-6})  # fmt: skip


def test_the_initial_modulus_is_the_slope_inside_its_strain_range_only():
    # 70 GPa up to 0.1 %, then 20 GPa: the range 0.02-0.1 % sees the first slope alone;
    # the isotropic rows (stage 0, at larger strain) are left out
    e1 = np.linspace(0.0, 3e-3, 31)
    q = np.where(e1 <= 1e-3, 70e9 * e1, 70e6 + 20e9 * (e1 - 1e-3))
    stage = np.r_[np.zeros(3), np.ones(28)]
    h = _curve(np.r_[[5e-4, 6e-4, 7e-4], e1[3:]], np.r_[[0.0, 0.0, 0.0], q[3:]], stage=stage)
    assert initial_modulus(h) == pytest.approx(70e9, rel=1e-9)
    assert initial_modulus(h, strain_range=(1.5e-3, 3e-3)) == pytest.approx(20e9, rel=1e-9)
    # noisy: the least-squares slope of the rows in the range (NumPy's fit of them)
    rng = np.random.default_rng(1)
    noisy = 70e9 * e1 + rng.normal(0.0, 1e6, e1.size)
    sel = (e1 >= 2e-4) & (e1 <= 1e-3)
    x, y = e1[sel], noisy[sel]
    by_hand = np.sum((x - x.mean()) * (y - y.mean())) / np.sum((x - x.mean()) ** 2)
    assert initial_modulus(_curve(e1, noisy)) == pytest.approx(by_hand, rel=1e-9)
    # (the isotropic row at 0.05 % would make it 3)
    with pytest.raises(ValueError, match=r"2 history rows .* in \[0.00035, 0.00055\]"):
        initial_modulus(h, strain_range=(3.5e-4, 5.5e-4))
    with pytest.raises(ValueError, match="expected \\(low, high\\)"):
        initial_modulus(h, strain_range=(1e-3, 1e-4))


def test_dilatancy_is_the_turn_of_the_volumetric_strain_and_the_rise_after_it():
    e1 = np.linspace(0.0, 1e-2, 101)
    ev = np.where(e1 < 4e-3, -0.5 * e1, -2e-3 + 0.8 * (e1 - 4e-3))  # turns at 0.4 %
    d = dilatancy(_curve(e1, 1e9 * e1, ev))
    assert d.compaction == pytest.approx(-2e-3, rel=1e-12)
    assert d.onset_strain == pytest.approx(4e-3, rel=1e-12)
    assert d.final == pytest.approx(-2e-3 + 0.8 * 6e-3, rel=1e-12)
    assert d.dilation == pytest.approx(0.8 * 6e-3, rel=1e-12)
    # a sample that never compacts turns at once; one that compacts to the end has not
    # turned (the onset is not its last row)
    rising = dilatancy(_curve(e1, 1e9 * e1, 0.2 * e1))
    assert rising.compaction == 0.0 and rising.onset_strain == 0.0
    assert rising.dilation == pytest.approx(0.2 * 1e-2, rel=1e-12)
    falling = dilatancy(_curve(e1, 1e9 * e1, -0.3 * e1))
    assert falling.compaction == pytest.approx(-3e-3, rel=1e-12)
    assert math.isnan(falling.onset_strain) and falling.dilation == 0.0
    # the history's own zero (the solver's, at the axial stage's start), not its first row
    shifted = dilatancy(_curve(e1[10:], 1e9 * e1[10:], ev[10:]))
    assert shifted.compaction == pytest.approx(-2e-3, rel=1e-12)
    with pytest.raises(ValueError, match="history has no 'volumetric_strain'"):
        dilatancy(_curve(e1, 1e9 * e1))


def test_damage_localization_by_hand():
    area = np.array([1.0, 1.0, 2.0])
    damage = np.array([0.5, 1.0, 0.0])
    total = 1.0 * 1.0 + 0.5 * 1.0
    # the most damaged quarter of the area is grain 1 alone; 3/8 takes half of grain 0 too
    assert damage_localization(damage, area, share=0.25) == pytest.approx(1.0 / total)
    assert damage_localization(damage, area, share=0.375) == pytest.approx(1.25 / total)
    # uniform damage: the share itself; damage confined to less area than the share: 1
    rng = np.random.default_rng(4)
    a = rng.uniform(1.0, 2.0, 200)
    assert damage_localization(np.full(200, 0.3), a) == pytest.approx(0.1, rel=1e-12)
    d = np.zeros(200)
    d[7] = 0.9
    assert damage_localization(d, a) == pytest.approx(1.0, rel=1e-12)
    # the grains' order does not matter
    d = rng.random(200)
    order = rng.permutation(200)
    assert damage_localization(d[order], a[order]) == pytest.approx(damage_localization(d, a),
                                                                   rel=1e-12)  # fmt: skip
    assert math.isnan(damage_localization(np.zeros(3), area))
    with pytest.raises(ValueError, match=r"share is 1\.5; expected an area share"):
        damage_localization(damage, area, share=1.5)
    with pytest.raises(ValueError, match="damage has 3 grains and area 2"):
        damage_localization(damage, area[:2])
    with pytest.raises(ValueError, match=r"area must be positive; grain 1 has 0\.0"):
        damage_localization(damage, [1.0, 0.0, 1.0])
