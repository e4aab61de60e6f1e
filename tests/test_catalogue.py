"""The one catalogue step: the noise floor, the detection plan, the rupture-speed limit, the
headline b-value, and ``labquake detect`` without a threshold."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr

from labquake.catalog import (
    DETECTION_DEFAULTS,
    catalogue_run,
    detect_events,
    loading_start,
    noise_floor,
    p_wave_speed,
    plan_detection,
)
from labquake.catalog.noise import noise_spectrum, surrogate_noise
from labquake.catalog.synthetic import Rupture, fault_grid, render
from labquake.data_schema import read_catalog, validate_catalog, write_run
from labquake.stats import catalogue_b_value

from .conftest import fault_dataset

DT = 1e-7


def _noisy_fault(seed=0, nt=4000, nx=40, median=0.4, sigma=0.25, v_load=0.5):
    rng = np.random.default_rng(seed)
    v = median + sigma * rng.standard_normal((nt, nx))
    return fault_dataset(v, loading_velocity=v_load), rng


def test_noise_floor_recovers_the_median_and_sigma_of_a_gaussian_floor_under_events():
    ds, _ = _noisy_fault()
    v = ds["slip_rate"].values.copy()
    v[1000:1020, 5:30] += 8.0  # an event over 2 % of the plane: taken out, not averaged in
    ds["slip_rate"].values[:] = v
    nf = noise_floor(ds)
    # 4000 x 40 samples: the median's error is ~1.25 sigma / sqrt(n) = 8e-4 m/s
    assert nf.median == pytest.approx(0.4, abs=0.005)
    assert nf.sigma == pytest.approx(0.25, rel=0.02)
    # the event (500 samples) and its one-sample rim are out, the rest is in
    assert 0.99 < nf.quiet_fraction < 0.997


def test_noise_floor_refuses_a_window_without_samples_and_a_bad_sigma():
    ds, _ = _noisy_fault(nt=50)
    with pytest.raises(ValueError, match=r"noise window .* holds 0 samples"):
        noise_floor(ds, t_start=1.0)
    with pytest.raises(ValueError, match="n_sigma is -1"):
        noise_floor(ds, n_sigma=-1)


def test_surrogate_noise_has_the_spectrum_and_level_of_the_record():
    # a record correlated in time (a moving average over 4 samples): its surrogate must be
    # as correlated, not white
    rng = np.random.default_rng(3)
    white = rng.standard_normal((4100, 16))
    red = np.stack([np.convolve(white[:, j], np.ones(4) / 2, "valid") for j in range(16)], 1)
    ds = fault_dataset(red[:4096])
    spec = noise_spectrum(ds, n_sigma=50.0)
    fake = surrogate_noise(spec, 8000, seed=1)
    assert fake.shape == (8000, 16)
    assert np.std(fake) == pytest.approx(np.std(red), rel=0.01)

    def lag1(a):
        a = a - a.mean(axis=0)
        return float(np.sum(a[1:] * a[:-1]) / np.sum(a * a))

    # a 4-sample moving average has lag-1 autocorrelation 3/4
    assert lag1(red) == pytest.approx(0.75, abs=0.03)
    assert lag1(fake) == pytest.approx(lag1(red), abs=0.05)


def test_plan_takes_the_larger_of_the_loading_and_noise_thresholds():
    ds, _ = _noisy_fault(sigma=0.25, v_load=0.5)
    plan = plan_detection(ds)
    nf = plan.noise
    assert plan.threshold == max(5 * 0.5, nf.median + 6 * nf.sigma)
    assert plan.threshold == 2.5 and "loading velocity" in plan.rule
    noisy, _ = _noisy_fault(sigma=0.8, v_load=0.5)
    plan = plan_detection(noisy)
    assert plan.threshold == pytest.approx(plan.noise.median + 6 * plan.noise.sigma)
    assert plan.threshold > 2.5
    # event criteria: 3 samples in time, 3 stations, 2 us of stress each side
    assert plan.options["min_duration"] == pytest.approx(2 * DT, rel=1e-6)
    assert plan.options["min_duration"] < 2 * DT
    assert plan.options["min_stations"] == DETECTION_DEFAULTS.min_stations == 3
    assert plan.options["stress_window"] == 20
    # no loading velocity: the noise alone; no noise either: an error that says what to give
    bare = fault_dataset(np.zeros((100, 5)))
    with pytest.raises(ValueError, match="no threshold given and none can be derived"):
        plan_detection(bare)


def test_catalogue_keeps_a_rupture_and_drops_one_sample_bursts():
    x, t = fault_grid(n_stations=40, length=2e-3, n_samples=3000, dt=DT)
    rng = np.random.default_rng(7)
    field = 0.4 + 0.25 * rng.standard_normal((t.size, x.size))
    # noise bursts of one sample at one to three stations, well above 5 V_load
    for k in range(40):
        i, j = 50 + 70 * k, rng.integers(0, 37)
        field[i, j : j + 1 + k % 3] += 6.0
    rupture = Rupture(t0=200e-6, x0=1e-3, x_left=0.2e-3, x_right=1.8e-3, v_r=2000.0,
                      slip_rate=6.0, rise_time=0.5e-6)  # fmt: skip
    ds, truth = render([rupture], x, t, noise=field)
    ds.attrs["loading_velocity"] = 0.5
    everything = detect_events(ds, 2.5)
    assert len(everything) >= 40  # 5 V_load alone catalogues the bursts
    events = catalogue_run(ds)
    validate_catalog(events, families=True)
    assert len(events) == 1
    assert events["t_hypo"][0] == pytest.approx(truth["t_hypo"][0], abs=2 * DT)
    assert events.attrs["detection_rule"].startswith("the larger of")
    assert events.attrs["noise_median"] == pytest.approx(0.4, abs=0.02)


def test_catalogue_starts_at_the_loading_stage(tmp_path):
    x, t = fault_grid(n_stations=30, length=1.5e-3, n_samples=1000, dt=DT)
    early = Rupture(t0=10e-6, x0=7e-4, x_left=1e-4, x_right=1.4e-3, v_r=2000.0, slip_rate=5.0,
                    rise_time=0.5e-6)  # fmt: skip
    late = Rupture(t0=60e-6, x0=7e-4, x_left=1e-4, x_right=1.4e-3, v_r=2000.0, slip_rate=5.0,
                   rise_time=0.5e-6)  # fmt: skip
    ds, _ = render([early, late], x, t, noise=0.05, seed=1)
    ds.attrs["loading_velocity"] = 0.5
    th = np.arange(0, 100e-6, 1e-6)
    history = xr.Dataset({"stage": ("time", (th >= 40e-6).astype(float), {"units": "1"})},
                         coords={"time": ("time", th, {"units": "s"})})  # fmt: skip
    events = catalogue_run(ds, history)
    assert len(events) == 1 and events["t_hypo"][0] > 40e-6
    assert events.attrs["detection_start"] == th[np.argmax(th >= 40e-6)]
    assert len(catalogue_run(ds)) == 2  # without a history: the whole record


def test_a_record_of_one_station_is_catalogued_without_families():
    """One station gives events without a moment (NaN magnitudes, warned of by
    detect_events); the clustering then refused the whole catalogue."""
    x, t = fault_grid(n_stations=30, length=1.5e-3, n_samples=1000, dt=DT)
    first = Rupture(t0=20e-6, x0=7e-4, x_left=1e-4, x_right=1.4e-3, v_r=2000.0, slip_rate=5.0,
                    rise_time=0.5e-6)  # fmt: skip
    second = Rupture(t0=60e-6, x0=7e-4, x_left=1e-4, x_right=1.4e-3, v_r=2000.0,
                     slip_rate=5.0, rise_time=0.5e-6)  # fmt: skip
    ds, _ = render([first, second], x, t, noise=0.05, seed=1)
    ds.attrs["loading_velocity"] = 0.5
    one = ds.isel(x=[15])
    with pytest.warns(UserWarning) as said:
        events = catalogue_run(one, min_stations=1)
    messages = [str(w.message) for w in said]
    assert any(m.startswith("the run has one station") for m in messages), messages
    assert any(m.startswith("catalogue_run: not formed: 2 of 2 events have no magnitude")
               for m in messages), messages  # fmt: skip
    assert len(events) == 2 and events["magnitude"].isna().all()
    assert "family_id" not in events and events.attrs["families"].startswith("not formed")
    validate_catalog(events, families=False)
    with pytest.warns(UserWarning, match="the run has one station") as said:
        assert len(catalogue_run(one, cluster=False, min_stations=1)) == 2
    assert not [w for w in said if str(w.message).startswith("catalogue_run")]  # none asked


def test_a_rupture_velocity_above_the_p_wave_speed_is_reported_unresolved():
    x, t = fault_grid(n_stations=60, length=3e-3, n_samples=300, dt=DT)
    fast = Rupture(t0=5e-6, x0=1.5e-3, x_left=0.0, x_right=3e-3, v_r=12000.0, slip_rate=2.0,
                   rise_time=2e-6)  # fmt: skip
    ds, _ = render([fast], x, t)
    free = detect_events(ds, 0.5)
    assert free["rupture_velocity"][0] > 10000.0 and not free["rupture_velocity_unresolved"][0]
    ds.attrs.update(density=2700.0, poisson_ratio=0.29)  # G = 27.1 GPa: c_P = 5.84 km/s
    c_p = p_wave_speed(ds.attrs)
    assert c_p == pytest.approx(np.sqrt(2 * 27.1e9 * 0.71 / (0.42 * 2700.0)))
    capped = detect_events(ds, 0.5)
    assert np.isnan(capped["rupture_velocity"][0]) and capped["rupture_velocity_unresolved"][0]
    assert capped.attrs["max_rupture_velocity"] == c_p
    ds.attrs["p_wave_speed"] = 18000.0  # the run's own statement wins (a diamond's)
    assert not detect_events(ds, 0.5)["rupture_velocity_unresolved"][0]
    with pytest.raises(ValueError, match="max_rupture_velocity must be a positive speed"):
        detect_events(ds, 0.5, max_rupture_velocity=-1.0)


def test_a_front_that_crosses_its_stations_within_a_sample_is_unresolved_and_bounded():
    """At 0.1 µs a 3 km/s front crosses a 0.3 mm patch (6 stations) in one sample: its fit is
    the sampling's, reported unresolved, with a lower bound below the truth and no upper
    one; the same front over 3 mm (ten samples) is resolved, its interval about the
    truth; over 0.6 mm (two samples) its interval is bounded but more than a factor 2
    wide: unresolved."""
    x, t = fault_grid(n_stations=60, length=3e-3, n_samples=300, dt=DT)
    short = Rupture(t0=5e-6, x0=1.5e-3, x_left=1.35e-3, x_right=1.65e-3, v_r=3000.0,
                    rise_time=2e-6)  # fmt: skip
    ev = detect_events(render([short], x, t)[0], 0.5)
    assert len(ev) == 1 and ev["n_stations"][0] >= 6
    assert ev["rupture_velocity_unresolved"][0] and np.isnan(ev["rupture_velocity"][0])
    assert np.isnan(ev["rupture_velocity_max"][0])
    assert 0.0 < ev["rupture_velocity_min"][0] <= 3000.0
    wide = Rupture(t0=5e-6, x0=1.5e-3, x_left=0.0, x_right=3e-3, v_r=3000.0, rise_time=2e-6)
    ev = detect_events(render([wide], x, t)[0], 0.5)
    lo, vr, hi = (ev[f"rupture_velocity{k}"][0] for k in ("_min", "", "_max"))
    assert not ev["rupture_velocity_unresolved"][0]
    assert lo <= 3000.0 <= hi and lo < vr < hi and hi < 1.2 * lo
    patch = Rupture(t0=5e-6, x0=1.5e-3, x_left=1.2e-3, x_right=1.8e-3, v_r=3000.0,
                    rise_time=2e-6)  # fmt: skip
    ev = detect_events(render([patch], x, t)[0], 0.5)
    lo, hi = ev["rupture_velocity_min"][0], ev["rupture_velocity_max"][0]
    assert lo <= 3000.0 <= hi and hi > 2.0 * lo and ev["rupture_velocity_unresolved"][0]


def test_the_rupture_velocity_interval_covers_the_truth_and_is_narrow_where_resolved():
    """80 ruptures of random speed (1.5-5.5 km/s), extent (1-3.5 mm) and hypocentre, on
    jittered stations and sample times with noise: the 95 % interval holds the true speed
    for at least 90 % of them (72 of 80: a nominal 95 % falls below that by chance once in
    about 55 such draws), yet resolves nearly all, to a median width of under ±15 %, the
    point estimate within 3 % in the median."""
    rng = np.random.default_rng(0)
    rows = []
    for k in range(80):
        x, t = fault_grid(n_stations=80, length=4e-3, n_samples=200, dt=DT, jitter_x=0.5,
                          jitter_t=0.5, seed=k)  # fmt: skip
        v_r, length = rng.uniform(1500.0, 5500.0), rng.uniform(1e-3, 3.5e-3)
        left = rng.uniform(0.0, 4e-3 - length)
        rup = Rupture(t0=3e-6, x0=left + rng.uniform(0.2, 0.8) * length, x_left=left,
                      x_right=left + length, v_r=v_r, rise_time=2e-6)  # fmt: skip
        ev = detect_events(render([rup], x, t, noise=0.05, seed=k)[0], 0.5)
        assert len(ev) == 1
        rows.append((v_r, *ev.loc[0, ["rupture_velocity", "rupture_velocity_min",
                                      "rupture_velocity_max"]]))  # fmt: skip
    truth, vr, lo, hi = np.array(rows, float).T
    covered = (lo <= truth) & ((truth <= hi) | np.isnan(hi))
    assert covered.mean() >= 0.9
    assert np.isfinite(vr).mean() >= 0.95
    assert np.nanmedian(hi / lo) < 1.3 and np.nanmedian(np.abs(vr / truth - 1)) < 0.03


def test_arrivals_converging_on_the_hypocentre_are_an_unresolved_front():
    """Two fronts nucleate together near the ends and run inwards: the hypocentre of tied
    first crossings is their mean position, the middle, and the arrival times fall with
    distance from it (a negative slowness).  The fit is reported unresolved, not as a NaN
    no one flagged."""
    x, t = fault_grid(n_stations=60, length=3e-3, n_samples=300, dt=DT)
    x0 = x[4], x[-5]
    left = Rupture(t0=5e-6, x0=x0[0], x_left=x0[0], x_right=1.5e-3, v_r=2000.0)
    right = Rupture(t0=5e-6, x0=x0[1], x_left=1.5e-3, x_right=x0[1], v_r=2000.0)
    ev = detect_events(render([left, right], x, t)[0], 0.5)
    assert len(ev) == 1 and ev["x_hypo"][0] == pytest.approx(1.5e-3)
    assert ev["rupture_velocity_unresolved"][0] and np.isnan(ev["rupture_velocity"][0])
    # no bound either way: the arrivals run backwards (a speed bound from a negative
    # slowness would be meaningless, and counted "above c_P")
    assert np.isnan(ev["rupture_velocity_min"][0]) and np.isnan(ev["rupture_velocity_max"][0])
    # the same on a short pair, whose fit's upper slowness bound is above zero
    x0 = x[27], x[32]
    left = Rupture(t0=5e-6, x0=x0[0], x_left=x0[0], x_right=x[29], v_r=2000.0)
    right = Rupture(t0=5e-6, x0=x0[1], x_left=x[30], x_right=x0[1], v_r=2000.0)
    ev = detect_events(render([left, right], x, t)[0], 0.5)
    assert len(ev) == 1 and ev["rupture_velocity_unresolved"][0]
    assert np.isnan(ev["rupture_velocity_min"][0])


def test_catalogue_b_value_needs_ten_events_at_or_above_mc():
    few = catalogue_b_value(np.linspace(-6, -5, 7))
    assert np.isnan(few.b) and few.n == 7 and "at least 10" in few.reason
    rng = np.random.default_rng(0)
    mags = -6 + rng.exponential(1 / np.log(10), 2000)  # b = 1 above -6
    fit = catalogue_b_value(mags)
    assert fit.reason == "" and fit.b == pytest.approx(1.0, abs=0.1)


def test_detect_without_a_threshold_uses_the_catalogue_step(tmp_path):
    ds, _ = _noisy_fault(nt=600, nx=20)
    write_run(ds, tmp_path / "run.nc")
    script = Path(sys.executable).with_name("labquake")
    proc = subprocess.run([str(script), "detect", "run.nc", "-o", "ev.csv"], capture_output=True,
                          text=True, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "0 events -> ev.csv\n"
    assert "threshold 2.5 m/s" in proc.stderr
    events = read_catalog(tmp_path / "ev.csv")
    assert events.attrs["threshold"] == 2.5 and events.attrs["detection_min_stations"] == 3


def test_catalogue_b_value_without_a_slope_is_nan_with_the_reason():
    # every complete event in one bin: b_value has no slope; the rule says so, not crashes
    fit = catalogue_b_value([-5.2] * 20 + [-5.0] * 10)
    assert np.isnan(fit.b) and fit.reason.startswith("no b-value")


def test_a_record_that_ends_before_the_loading_stage_has_no_events():
    x, t = fault_grid(n_stations=30, length=1.5e-3, n_samples=300, dt=DT)
    closing = Rupture(t0=10e-6, x0=7e-4, x_left=1e-4, x_right=1.4e-3, v_r=2000.0,
                      slip_rate=5.0, rise_time=0.5e-6)  # fmt: skip
    ds, _ = render([closing], x, t, noise=0.05, seed=1)
    ds.attrs["loading_velocity"] = 0.5
    th = np.arange(0, 100e-6, 1e-6)  # the loading starts at 40 us, the record ends at 30 us
    history = xr.Dataset({"stage": ("time", (th >= 40e-6).astype(float), {"units": "1"})},
                         coords={"time": ("time", th, {"units": "s"})})  # fmt: skip
    events = catalogue_run(ds, history)
    assert len(events) == 0 and events.attrs["detection_start"] >= 40e-6


def test_a_run_stopped_in_its_isotropic_stage_has_no_events():
    """A history with stages but no loading row (a run stopped or killed during stage 1):
    the loading has not started, so nothing is searched — not the whole record."""
    x, t = fault_grid(n_stations=30, length=1.5e-3, n_samples=300, dt=DT)
    closing = Rupture(t0=10e-6, x0=7e-4, x_left=1e-4, x_right=1.4e-3, v_r=2000.0,
                      slip_rate=5.0, rise_time=0.5e-6)  # fmt: skip
    ds, _ = render([closing], x, t, noise=0.05, seed=1)
    ds.attrs["loading_velocity"] = 0.5
    th = np.arange(0, 30e-6, 1e-6)
    history = xr.Dataset({"stage": ("time", np.zeros(th.size), {"units": "1"})},
                         coords={"time": ("time", th, {"units": "s"})})  # fmt: skip
    assert loading_start(history) == np.inf
    assert len(catalogue_run(ds, history)) == 0
    assert len(catalogue_run(ds)) == 1  # the same record without stages: searched whole
