"""labquake.stats.stick_slip on records whose locked and creeping shares are known."""

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from labquake.solver import load_scene
from labquake.stats import stick_slip

from .conftest import fault_dataset

DT, NX = 1e-7, 20


def _record(v, **attrs):
    ds = fault_dataset(v, loading_velocity=1.0, density=2700.0, **attrs)
    t = ds["time"].values
    stage = (t >= 10 * DT).astype(float)
    sigma1 = np.full(t.size, 100e6)
    return ds, xr.Dataset({"stage": ("time", stage), "sigma1": ("time", sigma1)},
                          coords={"time": t})  # fmt: skip


def _event(t_start, t_end, x_min, x_max, **kw):
    row = dict(event_id=0, t_start=t_start, t_end=t_end, duration=t_end - t_start,
               t_hypo=t_start, x_min=x_min, x_max=x_max, extent=x_max - x_min,
               n_stations=NX, rupture_velocity=2000.0, stress_drop=5e6,
               rupture_velocity_unresolved=False)  # fmt: skip
    row.update(kw)
    return pd.DataFrame([row])


def test_locked_fraction_and_creep_share_of_a_known_record():
    nt = 110
    v = np.zeros((nt, NX))
    v[10:, :5] = 0.5  # a quarter of the fault creeps at half the loading velocity
    v[60:70, :] = 10.0  # a fault-wide event of 10 samples
    ds, history = _record(v)
    x = ds["x"].values
    t = ds["time"].values
    events = _event(t[60], t[69], x[0], x[-1])
    m = stick_slip(ds, history, events)
    assert m.loading_start == t[10]
    # outside the event, 15 of 20 stations are locked (0 < 0.1 V_load), 5 creep; both
    # measures weigh station-time (tributary weights: the end stations count half)
    w_x = np.full(NX, 1.0)
    w_x[[0, -1]] = 0.5
    assert m.locked_fraction == pytest.approx(w_x[5:].sum() / w_x.sum(), rel=1e-12)
    # slip: creep 0.5 m/s on 5 stations over the loading stage outside the event, against
    # the event's 10 m/s over the fault
    w_t = np.full(100, 1.0)  # the window's samples, its ends counting half
    w_t[[0, -1]] = 0.5
    creep = 0.5 * w_x[:5].sum() * (w_t.sum() - 10)
    event = 10.0 * w_x.sum() * 10
    assert m.creep_share == pytest.approx(creep / (creep + event))
    assert m.resolved_share == 1.0 and m.n_events == 1


def test_rupture_speeds_against_the_wave_speeds_and_the_large_event_drops():
    nt = 110
    v = np.zeros((nt, NX))
    ds, history = _record(v, p_wave_speed=5800.0, s_wave_speed=3200.0)
    t, x = ds["time"].values, ds["x"].values
    s1 = np.where(t < 50 * DT, 100e6, 80e6)  # a 20 MPa drop of sigma1 across the event
    history = history.assign(sigma1=("time", s1))
    events = pd.concat([
        _event(t[48], t[52], x[0], x[-1], rupture_velocity=4000.0),  # above c_S
        _event(t[80], t[80], x[0], x[2], rupture_velocity=np.nan, n_stations=3,
               rupture_velocity_unresolved=True),  # one sample, above c_P: unresolved
    ], ignore_index=True)  # fmt: skip
    events["event_id"] = [0, 1]
    m = stick_slip(ds, history, events, window=1e-6)
    # the unresolved fit counts above both speeds
    assert (m.n_above_cs, m.n_above_cp, m.n_unresolved_velocity) == (2, 1, 1)
    assert m.resolved_share == 0.5  # the second spans one sample
    (big,) = m.large_events
    assert big["sigma1_drop"] == pytest.approx(20e6)
    # Eqs. 1-3 at 60 degrees and constant sigma3: tau drops by dsigma1 sin(120)/2
    assert big["tau_drop_history"] == pytest.approx(20e6 * np.sin(np.radians(120)) / 2)
    assert big["stress_drop_catalogue"] == 5e6


def test_rupture_speeds_above_the_wave_speeds_are_counted_by_their_lower_bound():
    """With the catalogue's 95 % interval's lower bound, a front counts above a wave speed
    only when its bound is: a point estimate above c_S whose bound is not does not count,
    an unresolved fit counts where its bound says, not above both."""
    ds, history = _record(np.zeros((110, NX)), p_wave_speed=5800.0, s_wave_speed=3200.0)
    t, x = ds["time"].values, ds["x"].values
    events = pd.concat([
        _event(t[20], t[24], x[0], x[5], rupture_velocity=4000.0,
               rupture_velocity_min=3500.0),  # above c_S by its lower bound
        _event(t[30], t[34], x[0], x[5], rupture_velocity=3400.0,
               rupture_velocity_min=2900.0),  # above c_S, but not its lower bound
        _event(t[40], t[44], x[0], x[5], rupture_velocity=np.nan,
               rupture_velocity_unresolved=True, rupture_velocity_min=6500.0),  # above c_P
        _event(t[50], t[54], x[0], x[5], rupture_velocity=np.nan,
               rupture_velocity_unresolved=True, rupture_velocity_min=1500.0),  # no bound up
    ], ignore_index=True)  # fmt: skip
    events["event_id"] = range(4)
    m = stick_slip(ds, history, events)
    assert (m.n_above_cs, m.n_above_cp, m.n_unresolved_velocity) == (2, 1, 2)


def test_a_shear_runs_large_event_drop_is_the_plates_shear_stress_drop():
    """On a shear run σ1 is the servo's normal stress and the plate's τ is recorded: the
    shear-stress drop is τ's, not Eqs. 1-3 of a fault at 0°, which would give 0."""
    nt = 110
    ds, history = _record(np.zeros((nt, NX)), p_wave_speed=5800.0, s_wave_speed=3200.0)
    ds.attrs["fault_angle_deg"] = 0.0
    t, x = ds["time"].values, ds["x"].values
    tau = np.where(t < 50 * DT, 18e6, 3e6)  # a 15 MPa drop of the plate's shear stress
    sig = np.where(t < 50 * DT, 50e6, 49.5e6)  # the servo's normal stress barely moves
    history = history.assign(sigma1=("time", sig), shear_stress_applied=("time", tau))
    events = _event(t[48], t[52], x[0], x[-1], rupture_velocity=2000.0)
    (big,) = stick_slip(ds, history, events, window=1e-6).large_events
    assert big["tau_drop_history"] == pytest.approx(15e6)
    assert big["sigma1_drop"] == pytest.approx(0.5e6)


def test_the_weighting_is_a_checked_scene_key_recorded_in_the_config():
    assert load_scene("demo").czm_weighting == "per_side"
    assert load_scene("triaxial-small", czm_weighting="shared").czm_weighting == "shared"
    with pytest.raises(ValueError, match="scene key 'czm_weighting' is 'half'"):
        load_scene("shear", czm_weighting="half")


def test_backward_slip_is_not_locked_and_the_fraction_weighs_station_time():
    """(a) Half the fault slipping backwards at the loading velocity, ten times the locked
    limit: half the station-time is locked, not all of it.  (b) Irregular sampling: locked
    during 100 samples 1 % of the time, creeping during 100 sparse samples the rest: the
    locked station-time is 1 %, not the half of the samples."""
    nt = 110
    v = np.zeros((nt, NX))
    v[:, : NX // 2] = -1.0
    ds, history = _record(v)
    w_x = np.full(NX, 1.0)
    w_x[[0, -1]] = 0.5
    m = stick_slip(ds, history, _event(0.0, 0.0, 0.0, 0.0).iloc[:0])
    assert m.locked_fraction == pytest.approx(w_x[NX // 2 :].sum() / w_x.sum(), rel=1e-12)
    t = np.concatenate([np.linspace(0.0, 1e-6, 100, endpoint=False),
                        np.linspace(1e-6, 1e-4, 100)])  # fmt: skip
    v = np.zeros((t.size, NX))
    v[100:] = 0.5  # creeping at half the loading velocity after the dense stretch
    ds = fault_dataset(v, t=t, loading_velocity=1.0, density=2700.0)
    history = xr.Dataset({"stage": ("time", np.ones(t.size)),
                          "sigma1": ("time", np.full(t.size, 1e8))}, coords={"time": t})
    m = stick_slip(ds, history, _event(0.0, 0.0, 0.0, 0.0).iloc[:0])
    wt = np.zeros(t.size)
    d = np.diff(t)
    wt[:-1] += 0.5 * d
    wt[1:] += 0.5 * d
    assert m.locked_fraction == pytest.approx(wt[:100].sum() / wt.sum(), rel=1e-12)
    assert m.locked_fraction < 0.011


def test_a_run_that_never_loaded_has_no_stick_slip_measures():
    """A run stopped or failed during the confinement (no history sample of stage 1): the
    fractions are NaN, not the confinement's record measured as a loading stage."""
    v = np.zeros((50, NX))
    ds, history = _record(v)
    history["stage"][:] = 0.0
    m = stick_slip(ds, history, _event(0.0, 0.0, 0.0, 0.0).iloc[:0])
    assert np.isnan(m.locked_fraction) and np.isnan(m.creep_share)
    assert m.loading_start == np.inf
