"""detect_events on synthetic ruptures with ground truth, hard cases and invariances."""

import numpy as np
import pandas as pd
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from labquake.catalog import detect_events, synthetic
from labquake.catalog.synthetic import Rupture, fault_grid, match_events, render
from labquake.data_schema import EVENT_COLUMNS, time_weights, validate_catalog

from .conftest import fault_dataset

GRID = dict(n_stations=120, length=6e-3, n_samples=600, dt=1e-7)
DX = GRID["length"] / (GRID["n_stations"] - 1)
DT = GRID["dt"]
THRESHOLD = 0.05  # m/s; ruptures slip at ~1 m/s


def assert_recovered(ev, truth, *, dx=DX, dt=DT, moment_rtol=0.05):
    """The issue's accuracy targets, event by event."""
    validate_catalog(ev)
    pairs, recall, precision = match_events(
        ev, truth, time_tolerance=2 * dt, distance_tolerance=2 * dx
    )
    assert recall == 1.0 and precision == 1.0, (recall, precision)
    for i, j in pairs:
        tr, d = truth.iloc[i], ev.iloc[j]
        assert abs(d.x_hypo - tr.x_hypo) <= 2 * dx
        assert abs(d.t_hypo - tr.t_hypo) <= 2 * dt
        assert abs(d.extent - tr.extent) <= 3 * dx
        assert abs(d.duration - tr.duration) <= 3 * dt
        assert d.moment == pytest.approx(tr.moment, rel=moment_rtol)
        assert d.stress_drop == pytest.approx(tr.stress_drop, rel=0.05)
        assert d.stress_drop_energy == pytest.approx(tr.stress_drop_energy, rel=0.05)
        assert d.energy_dissipated == pytest.approx(tr.energy_dissipated, rel=0.05)
        assert d.energy_fracture == pytest.approx(tr.energy_fracture, rel=0.05)
        # linear slip weakening radiates nothing: E_R is a rounding-level share of E_D
        assert abs(d.energy_radiated) <= 0.01 * d.energy_dissipated
        assert bool(d.truncated) == bool(tr.truncated)
    return pairs


@pytest.mark.parametrize("bilateral", [True, False])
def test_crack(bilateral):
    ds, truth = synthetic.crack(bilateral=bilateral, grid=fault_grid(**GRID))
    ev = detect_events(ds, THRESHOLD)
    assert len(ev) == 1
    assert_recovered(ev, truth)
    # rupture velocity from the front arrival times
    assert ev.rupture_velocity[0] == pytest.approx(3000.0, rel=0.05)


@pytest.mark.parametrize("stress_rate", [1e11, -1e12])
def test_a_loaded_crack_has_the_truth_of_its_loaded_stress(stress_rate):
    """Loading at a rate comparable with the weakening (0.1 and -1 MPa/µs against 5 MPa over
    a rise time of microseconds): the drops and energies of the truth are those of the
    stress rendered, which is still linear in time over the slip."""
    x, t = fault_grid(**GRID)
    rup = Rupture(t0=12e-6, x0=3e-3, x_left=1.2e-3, x_right=4.8e-3)
    ds, truth = render([rup], x, t, stress_rate=stress_rate)
    ev = detect_events(ds, THRESHOLD)
    assert len(ev) == 1
    assert_recovered(ev, truth)
    unloaded = render([rup], x, t)[1]
    assert (truth.stress_drop[0] < unloaded.stress_drop[0]) == (stress_rate > 0)
    assert abs(truth.stress_drop[0] - unloaded.stress_drop[0]) > 0.01 * 5e6


def test_slip_pulse():
    ds, truth = synthetic.slip_pulse(grid=fault_grid(**GRID), rise_time=1.5e-6, v_r=2500.0)
    ev = detect_events(ds, THRESHOLD)
    assert_recovered(ev, truth)
    assert ev.rupture_velocity[0] == pytest.approx(2500.0, rel=0.05)


def test_two_simultaneous_ruptures_are_two_events():
    ds, truth = synthetic.simultaneous_pair(grid=fault_grid(**GRID))
    ev = detect_events(ds, THRESHOLD)
    assert len(ev) == 2
    assert ev.t_hypo[0] == ev.t_hypo[1]
    assert_recovered(ev, truth)


def test_overlapping_ruptures_are_one_connected_event():
    x, t = fault_grid(**GRID)
    a = Rupture(t0=10e-6, x0=1.5e-3, x_left=1e-3, x_right=3e-3)
    b = Rupture(t0=11e-6, x0=3.5e-3, x_left=2.9e-3, x_right=4.5e-3)  # overlaps a in space-time
    ds, truth = render([a, b], x, t)
    ev = detect_events(ds, THRESHOLD)
    assert len(ev) == 1
    assert ev.t_hypo[0] == pytest.approx(10e-6, abs=DT)
    assert ev.x_min[0] == pytest.approx(1e-3, abs=DX) and ev.x_max[0] == pytest.approx(
        4.5e-3, abs=DX
    )
    assert ev.moment[0] == pytest.approx(truth.moment.sum(), rel=0.05)


def test_edge_events_are_truncated():
    ds, truth = synthetic.edge_events(grid=fault_grid(**GRID))
    ev = detect_events(ds, THRESHOLD)
    assert len(ev) == 4
    assert ev.truncated.all() and truth.truncated.all()
    _, recall, _ = match_events(ev, truth, time_tolerance=3e-6, distance_tolerance=2 * DX)
    assert recall == 1.0


def test_non_uniform_stations_and_sampling():
    x, t = fault_grid(**GRID, jitter_x=0.6, jitter_t=0.6, seed=4)
    rups = [
        Rupture(t0=5e-6, x0=2e-3, x_left=0.8e-3, x_right=3.2e-3),
        Rupture(t0=30e-6, x0=4.4e-3, x_left=4.4e-3, x_right=5.6e-3, kind="pulse", rise_time=1e-6),
    ]
    ds, truth = render(rups, x, t)
    ev = detect_events(ds, THRESHOLD)
    # stations up to 1.3 dx apart, samples up to 1.3 dt: the targets in stations/samples
    assert_recovered(ev, truth, dx=1.3 * DX, dt=1.3 * DT)


def test_float32_fields_give_the_same_catalogue_to_float32_precision():
    ds, _ = synthetic.crack(grid=fault_grid(**GRID))
    ds32, _ = render(
        [Rupture(t0=float(ds.time[120]), x0=3e-3, x_left=1.2e-3, x_right=4.8e-3)], ds.x.values,
        ds.time.values, dtype=np.float32,
    )  # fmt: skip
    ds64, _ = render(
        [Rupture(t0=float(ds.time[120]), x0=3e-3, x_left=1.2e-3, x_right=4.8e-3)], ds.x.values,
        ds.time.values,
    )  # fmt: skip
    a, b = detect_events(ds32, THRESHOLD), detect_events(ds64, THRESHOLD)
    assert a.moment[0] == pytest.approx(b.moment[0], rel=1e-6)


def test_noisy_sequence_recall_and_precision():
    ds, truth = synthetic.gr_sequence(15, seed=7, noise=0.01, creep_rate=0.005)
    ev = detect_events(ds, 0.06, 0.04, min_samples=3)
    dt = float(ds.time[1] - ds.time[0])
    dx = float(ds.x[1] - ds.x[0])
    _, recall, precision = match_events(ev, truth, time_tolerance=2 * dt, distance_tolerance=2 * dx)
    assert len(truth) > 60
    assert recall >= 0.95 and precision >= 0.95, (recall, precision)


def test_clean_sequence_is_recovered_exactly():
    ds, truth = synthetic.gr_sequence(10, seed=3)
    ev = detect_events(ds, THRESHOLD)
    dt = float(ds.time[1] - ds.time[0])
    dx = float(ds.x[1] - ds.x[0])
    pairs, recall, precision = match_events(
        ev, truth, time_tolerance=2 * dt, distance_tolerance=2 * dx
    )
    assert recall == precision == 1.0
    # magnitudes: the GR sizes survive detection (partial onset cells cost < 0.1 unit)
    d = ev.magnitude.to_numpy()[pairs[:, 1]] - truth.magnitude.to_numpy()[pairs[:, 0]]
    assert np.max(np.abs(d)) < 0.1


def test_a_long_sequence_is_reloaded_and_never_under_its_minimum_stress():
    """Unloaded, a long sequence drains the stress wherever events overlap, below zero
    (negative dissipated energies, in the truth too).  Reloaded station by station, the
    stress stays at or above ``min_stress``, ends where it began, and the catalogue's
    energies and stress drops are those of the truth."""
    ds, truth = synthetic.gr_sequence(12, seed=11, min_stress=8e6)
    tau = ds["shear_stress"].values
    assert tau.min() >= 8e6 * (1 - 1e-9) and tau.min() < 8.5e6
    np.testing.assert_allclose(tau[-1], tau[0], rtol=0, atol=1e-3)  # [Pa]
    assert (truth.energy_dissipated > 0).all() and (truth.energy_heat > 0).all()
    # the drop is the weakening's less the loading over the slip (a few kPa in a few µs)
    assert ((truth.stress_drop < 5e6) & (truth.stress_drop > 0.99 * 5e6)).all()
    ev = detect_events(ds, THRESHOLD)
    pairs, recall, _ = match_events(ev, truth, time_tolerance=2 * DT, distance_tolerance=2 * DX)
    assert recall == 1.0 and (ev.energy_dissipated > 0).all()
    d, tr = ev.iloc[pairs[:, 1]], truth.iloc[pairs[:, 0]]
    big = tr.n_stations.to_numpy() >= 20  # (a few stations: the onset cells dominate)
    np.testing.assert_allclose(d.energy_dissipated[big], tr.energy_dissipated[big], rtol=0.05)
    np.testing.assert_allclose(d.stress_drop[big], tr.stress_drop[big], rtol=0.05)
    drained, _ = synthetic.gr_sequence(12, seed=11, stress_rate=0.0, tau_initial=30e6)
    assert drained["shear_stress"].values.min() < 0.0  # (what the reloading is for)


def test_nan_gaps_never_create_or_split_events():
    x, t = fault_grid(**GRID)
    rup = Rupture(t0=10e-6, x0=3e-3, x_left=1.5e-3, x_right=4.5e-3)
    clean, _ = render([rup], x, t)
    gappy, _ = render([rup], x, t, nan_fraction=0.02, seed=1)
    ev = detect_events(gappy, THRESHOLD)
    assert len(ev) == 1 and bool(ev.gap[0]) and not bool(ev.truncated[0])
    ev_clean = detect_events(clean, THRESHOLD)
    assert ev.moment[0] == pytest.approx(ev_clean.moment[0], rel=0.05)
    # a NaN block longer than max_gap cuts the record: documented as gap + truncated
    v = clean.slip_rate.values.copy()
    i = int(np.searchsorted(t, 11e-6))
    v[i : i + 5, :] = np.nan
    cut = clean.assign(slip_rate=(("time", "x"), v, clean.slip_rate.attrs))
    ev = detect_events(cut, THRESHOLD, max_gap=2)
    assert len(ev) == 2 and ev.gap.all() and ev.truncated.all()
    # a long NaN run inside one station's span: the event stays one event, its moment is the
    # finite lower bound (the missing samples add nothing), flagged gap + truncated
    v = clean.slip_rate.values.copy()
    j = int(np.searchsorted(x, 3e-3))
    v[i : i + 5, j] = np.nan
    holed = clean.assign(slip_rate=(("time", "x"), v, clean.slip_rate.attrs))
    ev = detect_events(holed, THRESHOLD, max_gap=2)
    assert len(ev) == 1 and bool(ev.gap[0]) and bool(ev.truncated[0])
    # the catalogue says how much of the record was not searched: the 5-sample run only
    # (the short gaps are filled), the same in the chunked mode
    assert ev.attrs["missing_samples"] == 5 and ev.attrs["max_gap"] == 2
    assert detect_events(clean, THRESHOLD).attrs["missing_samples"] == 0
    assert np.isfinite(ev[["moment", "magnitude", "slip_mean", "energy_dissipated"]]).all(axis=None)
    assert ev.moment[0] < ev_clean.moment[0]
    assert ev.moment[0] == pytest.approx(ev_clean.moment[0], rel=0.01)  # one station in ~60
    # NaN alone never seeds an event
    empty = clean.assign(slip_rate=(("time", "x"), np.full(v.shape, np.nan), clean.slip_rate.attrs))
    with pytest.warns(UserWarning, match="NaN everywhere"):
        assert len(detect_events(empty, THRESHOLD)) == 0


def test_one_sample_spike_and_minimum_filters():
    v = np.zeros((50, 30))
    v[20, 10] = 1.0  # one sample on one station
    v[30:40, 5:25] = 1.0  # a real event
    ds = fault_dataset(v)
    ev = detect_events(ds, 0.5)
    assert len(ev) == 2
    spike = ev.iloc[0]
    assert spike.n_samples == 1 and spike.duration == 0.0 and spike.extent == 0.0
    assert np.isnan(spike.rupture_velocity)
    filtered = detect_events(ds, 0.5, min_samples=2)
    assert len(filtered) == 1 and filtered.n_samples[0] == 200
    assert len(detect_events(ds, 0.5, min_duration=5e-7)) == 1
    assert len(detect_events(ds, 0.5, min_extent=1e-4)) == 1
    assert len(detect_events(ds, 0.5, min_stations=2)) == 1


def test_empty_field_gives_empty_typed_catalogue():
    ev = detect_events(fault_dataset(np.zeros((20, 10))), 0.1)
    assert len(ev) == 0
    assert [c.name for c in EVENT_COLUMNS] == list(ev.columns[: len(EVENT_COLUMNS)])
    assert ev.dtypes["event_id"] == np.int64 and ev["truncated"].dtype.kind == "b"
    validate_catalog(ev)


def test_hysteresis_and_merge_tolerance():
    v = np.zeros((40, 20))
    v[10, 5] = 1.0  # seed
    v[11:15, 5] = 0.4  # grows below threshold, above threshold_off
    v[17:20, 5] = 0.4  # separated by 2 samples: a separate region with no seed
    ds = fault_dataset(v)
    ev = detect_events(ds, 0.5, 0.3)
    assert len(ev) == 1 and ev.n_samples[0] == 5
    merged = detect_events(ds, 0.5, 0.3, merge_samples=2)
    assert len(merged) == 1 and merged.n_samples[0] == 8
    assert len(detect_events(ds, 0.5, 0.3, merge_samples=1)) == 1
    assert detect_events(ds, 0.5, 0.3, merge_samples=1).n_samples[0] == 5
    # two seeded regions 3 stations apart: merged only with merge_stations >= 3
    v2 = np.zeros((20, 20))
    v2[5:8, 2:5] = 1.0
    v2[5:8, 8:11] = 1.0
    ds2 = fault_dataset(v2)
    assert len(detect_events(ds2, 0.5, merge_stations=2)) == 2
    assert len(detect_events(ds2, 0.5, merge_stations=3)) == 1


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"threshold": -1.0}, r"threshold must be a positive finite slip rate"),
        (
            {"threshold": 1.0, "threshold_off": 2.0},
            r"threshold_off must satisfy 0 <= threshold_off <= threshold=1.0",
        ),
        (
            {"threshold": 1.0, "merge_samples": -1},
            r"merge_samples must be a non-negative integer; got -1",
        ),
        ({"threshold": 1.0, "min_samples": 0}, r"min_samples must be a positive integer"),
        ({"threshold": 1.0, "connectivity": 3}, r"connectivity must be 1"),
        ({"threshold": 1.0, "block_rows": 0}, r"block_rows must be a positive integer"),
    ],
)
def test_bad_options_are_named(kwargs, match):
    with pytest.raises(ValueError, match=match):
        detect_events(fault_dataset(np.zeros((5, 5))), **kwargs)


def test_unknown_option_suggests_the_nearest():
    with pytest.raises(
        TypeError, match=r"unknown option 'merge_sample'; did you mean 'merge_samples'"
    ):
        detect_events(fault_dataset(np.zeros((5, 5))), 1.0, merge_sample=2)


def test_no_stress_gives_nan_stress_columns():
    ds, _ = synthetic.crack(grid=fault_grid(**GRID))
    ev = detect_events(ds.drop_vars("shear_stress"), THRESHOLD)
    assert np.isnan(ev.stress_drop[0]) and np.isnan(ev.energy_dissipated[0])
    assert ev.moment[0] > 0


# --------------------------------------------------------------------------- invariances
fields = st.integers(0, 2**31 - 1).map(lambda s: np.random.default_rng(s))


def _random_field(rng, nt=40, nx=15):
    from scipy import ndimage

    v = ndimage.gaussian_filter(rng.normal(size=(nt, nx)), (1.5, 1.0))
    v = np.clip(v / v.std(), 0, None)
    tau = 1e7 + 1e6 * rng.normal(size=(nt, nx))
    t = np.cumsum(rng.uniform(0.5, 1.5, nt)) * 1e-7
    x = np.cumsum(rng.uniform(0.5, 1.5, nx)) * 1e-5
    return v, tau, t, x


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rng=fields, shift=st.floats(-1e-3, 1e-3))
def test_time_shift_invariance(rng, shift):
    v, tau, t, x = _random_field(rng)
    a = detect_events(fault_dataset(v, t=t, x=x, tau=tau), 1.0, 0.5)
    b = detect_events(fault_dataset(v, t=t + shift, x=x, tau=tau), 1.0, 0.5)
    assert len(a) == len(b)
    for c in ("t_start", "t_end", "t_hypo"):
        np.testing.assert_allclose(b[c] - shift, a[c], rtol=0, atol=1e-15 + 1e-12 * abs(shift))
    for c in ("moment", "stress_drop", "energy_dissipated", "x_hypo", "extent", "n_samples"):
        np.testing.assert_allclose(b[c], a[c], rtol=1e-7)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(rng=fields)
def test_x_reversal_invariance(rng):
    v, tau, t, x = _random_field(rng)
    L = x[-1] + x[0]
    a = detect_events(fault_dataset(v, t=t, x=x, tau=tau), 1.0, 0.5)
    b = detect_events(fault_dataset(v[:, ::-1], t=t, x=L - x[::-1], tau=tau[:, ::-1]), 1.0, 0.5)
    assert len(a) == len(b)
    # the reversed views are measured in C order: no kernel compiled again for their layout
    from labquake.catalog import _detect_kernels as K

    for kernel in (K.measure_events, K.first_seed_pixels):
        layouts = {a.layout for sig in kernel.signatures for a in sig if hasattr(a, "layout")}
        assert layouts == {"C"}, (kernel, kernel.signatures)
    # the same events, ordered by start time then position along the (un)reversed fault
    a = a.iloc[np.lexsort((a.x_min.to_numpy(), a.t_start.to_numpy()))].reset_index(drop=True)
    b = b.iloc[np.lexsort((L - b.x_max.to_numpy(), b.t_start.to_numpy()))].reset_index(drop=True)
    np.testing.assert_allclose(L - b.x_hypo, a.x_hypo, rtol=0, atol=1e-12 * L)
    np.testing.assert_allclose(L - b.x_max, a.x_min, rtol=0, atol=1e-12 * L)
    for c in ("t_hypo", "duration", "moment", "slip_max", "stress_drop", "stress_drop_energy",
              "energy_dissipated", "energy_radiated", "rupture_velocity", "truncated"):  # fmt: skip
        np.testing.assert_allclose(b[c].astype(float), a[c].astype(float), rtol=1e-9, atol=1e-300)


@settings(
    max_examples=15,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    rng=fields,
    block=st.integers(1, 60),
    options=st.fixed_dictionaries(
        {
            "merge_samples": st.integers(0, 3),
            "merge_stations": st.integers(0, 2),
            "max_gap": st.integers(0, 4),
            "connectivity": st.sampled_from([1, 2]),
            "stress_window": st.integers(1, 6),
        }
    ),
    nan_run=st.integers(1, 5),
    float32=st.booleans(),
)
def test_chunked_equals_in_memory(tmp_path_factory, rng, block, options, nan_run, float32):
    from labquake.data_schema import write_run

    v, tau, t, x = _random_field(rng, nt=80)
    for i, j in zip(rng.integers(0, 80 - nan_run, 4), rng.integers(0, v.shape[1], 4), strict=True):
        v[i : i + nan_run, j] = np.nan
    v[rng.random(v.shape) < 0.01] = np.nan
    if float32:
        v, tau = v.astype(np.float32), tau.astype(np.float32)
    path = tmp_path_factory.mktemp("chunk") / "run.nc"
    write_run(fault_dataset(v, t=t, x=x, tau=tau), path, chunk_bytes=1024)
    a = detect_events(path, 1.0, 0.5, **options)
    b = detect_events(path, 1.0, 0.5, block_rows=block, **options)
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    assert a.attrs["missing_samples"] == b.attrs["missing_samples"]


def test_infinite_slip_rate_is_refused_and_all_nan_warns():
    import warnings

    from labquake.catalog import detect_events

    v = np.zeros((20, 6))
    v[7, 3] = np.inf
    ds = fault_dataset(v)
    with pytest.raises(ValueError, match=r"'slip_rate' is inf at time index 7, station 3"):
        detect_events(ds, 0.1)
    with pytest.raises(ValueError, match=r"'slip_rate' is inf at time index 7, station 3"):
        detect_events(ds, 0.1, block_rows=4)  # chunked: the index is the run's, not the block's
    with pytest.warns(UserWarning, match="NaN everywhere"):
        events = detect_events(fault_dataset(np.full((20, 6), np.nan)), 0.1)
    assert len(events) == 0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        detect_events(fault_dataset(np.zeros((20, 6))), 0.1)  # no warning without cause


def test_blocks_too_small_to_pay_for_themselves_are_warned_about(tmp_path, monkeypatch, capsys):
    # `--block-rows 1` on a 285038-sample run: minutes without a line; now warned at once
    import warnings

    from labquake.catalog import detect as detect_module
    from labquake.cli import main
    from labquake.data_schema import write_run

    v = np.zeros((60, 5))
    v[10:14, 1:3] = 1.0
    v[40:43, 3:5] = 2.0
    path = tmp_path / "run.nc"
    write_run(fault_dataset(v), path)
    whole = detect_events(path, 0.5)
    monkeypatch.setattr(detect_module, "_MANY_BLOCKS", 20)  # the real one: 10 000 blocks
    with pytest.warns(UserWarning) as rec:
        blocks = detect_events(path, 0.5, block_rows=1)
    assert len(rec) == 1 and rec[0].filename == __file__  # the caller's line
    assert str(rec[0].message) == (
        "detect_events: block_rows=1 cuts the run's 60 samples into 60 blocks, each with a "
        "fixed cost (about 0.4 ms: 0 s for this run), and prints nothing while it runs off a "
        "terminal; block_rows=60 (0 MB of slip rate a block) finds the same events"
    )
    pd.testing.assert_frame_equal(blocks, whole, check_exact=True)  # the same events
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        detect_events(path, 0.5, block_rows=3)  # 20 blocks: not too many
        monkeypatch.setattr(detect_module, "_BLOCK_BYTES", 8 * 5 * 2)  # memory allows 2 rows
        detect_events(path, 0.5, block_rows=2)  # many blocks, but none larger would fit
    # the command line says it before the long silent loop
    with pytest.warns(UserWarning, match=r"block_rows=1 cuts the run's 60 samples into 60"):
        assert main(["detect", str(path), "--threshold", "0.5", "--block-rows", "1",
                     "-o", str(tmp_path / "ev.csv")]) == 0  # fmt: skip
    assert "2 events" in capsys.readouterr().out


def test_stress_window_measures_the_static_drop_in_a_ringing_stress_field():
    """A 2 MPa static drop under a 10 MPa ring of period 10 samples: the samples just
    before/after the event read the ring's phase, a window of one period averages it out;
    a window of 1 is the default, bit for bit."""
    nt, nx = 200, 12
    t = np.arange(nt) * 1e-7
    v = np.zeros((nt, nx))
    v[100:103, 3:9] = 3.0  # the event: 3 samples, 6 stations
    k = np.arange(nt)[:, None]
    tau = np.where(k < 101, 20e6, 18e6) + 10e6 * np.sin(2 * np.pi * k / 10 + 0.3) * np.ones(nx)
    ds = fault_dataset(v, t=t, tau=tau)
    default = detect_events(ds, 1.0)
    one = detect_events(ds, 1.0, stress_window=1)
    pd.testing.assert_frame_equal(default, one, check_exact=True)
    assert abs(one.stress_drop[0] - 2e6) > 3e6  # the ring's phase, not the drop
    ten = detect_events(ds, 1.0, stress_window=10)
    assert ten.stress_drop[0] == pytest.approx(2e6, rel=1e-6)
    with pytest.raises(ValueError, match="stress_window must be a positive integer"):
        detect_events(ds, 1.0, stress_window=0)


_ENERGIES = ["energy_radiated", "energy_fracture", "energy_dissipated", "energy_heat"]


@pytest.mark.parametrize("block_rows", [None, 37])
def test_a_missing_stress_sample_where_the_station_slipped_leaves_the_energies_unknown(
    tmp_path, block_rows
):
    """Six stress samples missing at one station inside a crack, its slip rate present:
    the energies integrate the stress over the slip, so they are NaN and the event is
    flagged gap (skipping the samples quadrupled E_R); the stress drops, from the stress
    before and after, are the record's.  A sample missing from both fields, its slip rate
    filled, adds nothing to either, as before.  An infinite stress is refused.  The
    chunked mode gives the same."""
    from labquake.data_schema import write_run

    ds, _ = synthetic.crack(grid=fault_grid(n_stations=50, n_samples=400))
    opts = {} if block_rows is None else {"block_rows": block_rows}
    ref = detect_events(ds, 0.1)
    assert len(ref) == 1 and np.isfinite(ref[_ENERGIES].to_numpy()).all() and not ref.gap[0]
    v = ds.slip_rate.values
    inside = np.argwhere(v > 0.1)
    r, c = inside[len(inside) // 2]

    def detected(edit):
        d = ds.copy(deep=True)
        edit(d)
        path = tmp_path / f"run{len(list(tmp_path.iterdir()))}.nc"
        write_run(d, path)
        return detect_events(path, 0.1, **opts)

    def no_stress(d):
        d.shear_stress.values[r - 3 : r + 3, c] = np.nan

    ev = detected(no_stress)
    assert len(ev) == 1 and ev.gap[0] and not ev.truncated[0]
    assert np.isnan(ev[_ENERGIES].to_numpy()).all()
    for name in ("stress_drop", "stress_drop_energy", "moment", "slip_mean"):
        assert ev[name][0] == ref[name][0], name

    def neither(d):
        d.shear_stress.values[r, c] = np.nan
        d.slip_rate.values[r, c] = np.nan

    ev = detected(neither)
    assert ev.gap[0] and np.isfinite(ev[_ENERGIES].to_numpy()).all()

    def infinite(d):
        d.shear_stress.values[r, c] = np.inf

    with pytest.raises(ValueError, match=r"variable 'shear_stress' is inf at time index "
                                         rf"{r}, station {c} \(1 infinite values\)"):  # fmt: skip
        detected(infinite)


def test_a_record_of_one_station_has_its_slip_and_stress_drop_but_no_moment():
    """One station has no along-fault length: the event's slip and stress drop are the
    station's (its slip mean was NaN beside a finite slip_max, its stress drop NaN), its
    moment, magnitude and energies NaN (the moment was 0.0), with a warning.  One time
    sample is refused: an event's slip integrates its slip rate over time."""
    ds, _ = synthetic.crack(grid=fault_grid(n_stations=50, n_samples=400))
    whole = detect_events(ds, 0.1)
    one = ds.isel(x=[25])
    with pytest.warns(UserWarning, match=r"^the run has one station: events have no "
                                         r"along-fault extent"):  # fmt: skip
        ev = detect_events(one, 0.1)
    assert len(ev) == 1 and ev.n_stations[0] == 1
    v = one.slip_rate.values[:, 0]
    on = np.flatnonzero(v > 0.1)
    wt = time_weights(one.time.values)
    slip = float(np.sum(v[on[0] : on[-1] + 1] * wt[on[0] : on[-1] + 1]))
    assert ev.slip_mean[0] == ev.slip_max[0] == pytest.approx(slip, rel=1e-12)
    assert ev.stress_drop[0] == pytest.approx(whole.stress_drop[0], rel=0.05)
    assert np.isnan(ev[["moment", "magnitude", *_ENERGIES]].to_numpy()).all()
    validate_catalog(ev)
    with pytest.raises(ValueError, match=r"^the run has one time sample: event detection "
                                         r"needs at least two"):  # fmt: skip
        detect_events(ds.isel(time=[100]), 0.1)
