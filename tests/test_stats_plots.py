"""Figures carry the data and fits they claim; ``labquake plot`` writes them to PNG."""

import argparse

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from matplotlib.image import imread
from matplotlib.patches import Rectangle

from labquake.data_schema import column_units, write_catalog, write_run
from labquake.stats import (
    b_value,
    catalogue_b_value,
    omori_fit,
    plots,
    sequence_times,
    simulate_magnitudes,
    simulate_omori,
)
from labquake.stats._cli import add_plot_parser


def _events(n=60, seed=0):
    rng = np.random.default_rng(seed)
    extent = 10 ** rng.uniform(-4, -2.5, n)
    t_start = np.sort(rng.uniform(0, 4e-3, n))
    duration = extent / 2000
    moment = 1e12 * extent**2
    x_min = rng.uniform(0, 3e-3, n)
    frame = pd.DataFrame(
        {
            "event_id": np.arange(n),
            "t_start": t_start,
            "t_end": t_start + duration,
            "duration": duration,
            "t_hypo": t_start,
            "x_hypo": x_min,
            "x_min": x_min,
            "x_max": x_min + extent,
            "extent": extent,
            "moment": moment,
            "magnitude": 2 / 3 * (np.log10(moment) - 9.1),
            "stress_drop": 1e6 * 10 ** rng.normal(0, 0.1, n),
            "truncated": np.zeros(n, bool),
        }
    )
    frame.attrs["units"] = column_units(frame.columns)
    return frame


def _run(tmp_path):
    t = np.linspace(0, 5e-3, 200)
    x = np.linspace(0, 6e-3, 40)
    v = np.full((t.size, x.size), 1e-6)
    v[50:60, 5:20] = 1.0
    root = xr.Dataset(
        {"slip_rate": (("time", "x"), v, {"units": "m/s", "long_name": "slip rate"}),
         "shear_stress": (("time", "x"), np.full(v.shape, 3e7),
                          {"units": "Pa", "long_name": "shear stress"})},
        coords={"time": ("time", t, {"units": "s", "long_name": "time"}),
                "x": ("x", x, {"units": "m", "long_name": "position"})},
        attrs={"schema_version": "1", "source": "tests", "shear_modulus": 2.71e10,
               "out_of_plane_width": 1e-3},
    )  # fmt: skip
    strain = np.linspace(0, 0.01, t.size)
    history = xr.Dataset(
        {
            "sigma1": ("time", 180e6 + 1e10 * strain, {"units": "Pa", "long_name": "s1"}),
            "sigma3": ("time", np.full(t.size, 90e6), {"units": "Pa", "long_name": "s3"}),
            "axial_strain": ("time", strain, {"units": "1", "long_name": "strain"}),
            "friction_fault": (
                "time",
                0.25 + 0.01 * np.sin(t * 1e4),
                {"units": "1", "long_name": "mu"},
            ),
        },
        coords={"time": ("time", t, {"units": "s", "long_name": "time"})},
    )
    z = np.linspace(-200e-6, 200e-6, 81)
    prof = np.exp(-(z[None, :] ** 2) / (2 * (20e-6 + 1e-5 * np.arange(10)[:, None]) ** 2))
    interface = xr.Dataset(
        {"damage_profile": (("snapshot", "z"), prof, {"units": "1", "long_name": "damage"})},
        coords={
            "snapshot_time": (
                "snapshot",
                np.linspace(0, 5e-3, 10),
                {"units": "s", "long_name": "t"},
            ),
            "z": ("z", z, {"units": "m", "long_name": "z"}),
        },
    )
    path = tmp_path / "run.nc"
    write_run(root, path, groups={"history": history, "interface": interface})
    return path


def test_frequency_magnitude_figure_draws_the_fit():
    m = simulate_magnitudes(2000, 1.0, 1.0, 0.1, seed=1)
    fig = plots.plot_frequency_magnitude(m, 0.1, mc=1.0)
    est = b_value(m, 1.0, 0.1)
    fit_line = next(ln for ln in fig.axes[0].lines if ln.get_label().startswith("b = "))
    xs, ys = fit_line.get_data()
    assert np.allclose(ys, est.n * 10 ** (-est.b * (xs - 1.0)))
    assert f"{est.b:.2f}" in fit_line.get_label()
    # b-positive counts differences, not events: its line still starts at N(>= mc), the
    # count it is drawn over (at est.n it sat 2.3 times below it)
    fig = plots.plot_frequency_magnitude(m, 0.1, mc=1.0, method="positive")
    pos = b_value(m, 1.0, 0.1, "positive")
    line = next(ln for ln in fig.axes[0].lines if ln.get_label().startswith("b = "))
    xs, ys = line.get_data()
    assert pos.n < 0.6 * m.size and np.sum(m >= 0.95) == m.size
    assert np.allclose(ys, m.size * 10 ** (-pos.b * (xs - 1.0)))


def test_frequency_magnitude_figure_draws_no_line_where_the_catalogue_has_no_b_value():
    """Six events at or above Mc: the catalogue's b-value is none, and the figure's too (a
    line through a handful of events said b = 1.65 beside a summary that said none)."""
    m = np.round(np.array([-6.3, -6.0, -6.0, -6.0, -5.9, -5.8, -5.6, -5.5, -5.3, -5.1,
                           -4.9]), 1)  # fmt: skip
    head = catalogue_b_value(m, 0.1)
    assert np.isnan(head.b) and head.n == 6
    fig = plots.plot_frequency_magnitude(m, 0.1, mc=head.mc)
    assert not [ln for ln in fig.axes[0].lines if ln.get_label().startswith("b = ")]
    assert fig.axes[0].get_title().startswith(f"no b-value: 6 events at or above Mc "
                                              f"{head.mc:.2f}")  # fmt: skip
    ten = np.append(m, [-5.7, -5.4, -5.0, -4.7])  # ten at or above the same Mc
    fig = plots.plot_frequency_magnitude(ten, 0.1, mc=head.mc)
    assert [ln for ln in fig.axes[0].lines if ln.get_label().startswith("b = ")]


def test_omori_and_spacetime_figures():
    t = simulate_omori(50.0, 0.01, 1.1, 0.01, 100.0, seed=2)
    fit = omori_fit(t, 0.01, 100.0)
    fig = plots.plot_omori(t, 0.01, 100.0, fit=fit)
    curve = fig.axes[0].lines[-1]
    assert np.allclose(curve.get_data()[1], fit.rate(curve.get_data()[0]))
    ds = xr.Dataset(
        {"slip_rate": (("time", "x"), np.full((30, 10), 1e-3))},
        coords={"time": np.linspace(0, 1e-3, 30), "x": np.linspace(0, 1e-2, 10)},
    )
    events = _events(7)
    fig = plots.plot_slip_rate_spacetime(ds, events)
    boxes = [p for p in fig.axes[0].patches if isinstance(p, Rectangle)]
    assert len(boxes) == 7
    assert boxes[3].get_width() == pytest.approx(1e3 * events["duration"][3])
    stars = fig.axes[0].lines[0].get_data()
    assert np.allclose(stars[0], 1e3 * events["t_hypo"]) and np.allclose(
        stars[1], 1e3 * events["x_hypo"]
    )


def _families(n_families=30, seed=0):
    """A clustered catalogue: each family's first event, then offspring at Omori delays
    (c = 1 us, p = 1.1, on [0, 1 ms]) after its end; one straggler linked 3 ms late."""
    rng = np.random.default_rng(seed)
    rows = []
    for fam in range(n_families):
        t0 = 0.01 * fam
        delays = simulate_omori(4.0, 1e-6, 1.1, 0.0, 1e-3, seed=rng)
        rows.append((fam, t0, 1e-7, "mainshock"))
        rows += [(fam, t0 + 1e-7 + d, 1e-7, "aftershock") for d in delays]
    rows.append((0, 4e-3, 1e-7, "aftershock"))
    fam, t, duration, role = map(np.asarray, zip(*rows, strict=True))
    return pd.DataFrame({"family_id": fam, "t_hypo": t, "t_end": t + duration,
                         "duration": duration, "role": role})  # fmt: skip


def test_stacked_omori_figure_says_so_and_gives_k_its_unit():
    from labquake.stats._cli import _omori_figure

    events = _families()
    fig = _omori_figure(events, None)
    ax = fig.axes[0]
    assert ax.get_title().startswith("30 families stacked")
    assert "first event" in ax.get_xlabel()
    label = ax.lines[-1].get_label()
    assert "(sum of 30 families)" in label and "s$^{0." in label, label
    # default window: from the longest event to the last stacked time, the straggler 4 ms
    # late left out (it would read as an exponential cut-off); p comes back within its error
    rel = sequence_times(events, reference="first", origin="t_end")
    assert f"[1e-07, {rel[-2]:.3g}] s" in ax.get_title(), ax.get_title()
    p, err = (float(v) for v in label.split("p=")[1].split("±"))
    assert abs(p - 1.1) <= 2 * err and err < 0.15, label
    # an explicit window is used as given
    fig = _omori_figure(events, (1e-6, 5e-4))
    assert "[1e-06, 0.0005] s" in fig.axes[0].get_title()


def test_scaling_figure_reports_exponents():
    fig = plots.plot_scaling(_events(80))
    labels = [
        ln.get_label() for ax in fig.axes for ln in ax.lines if ln.get_label().startswith("exp")
    ]
    assert labels[1].startswith("exponent 2.00")  # moment = 1e12 extent^2 exactly


def _args(argv):
    parser = argparse.ArgumentParser()
    add_plot_parser(parser.add_subparsers(dest="command"))
    return parser.parse_args(["plot", *argv])


def test_cli_writes_run_figures(tmp_path, capsys):
    path = _run(tmp_path)
    events_path = tmp_path / "run.events.csv"
    write_catalog(_events(5), events_path)
    args = _args([str(path), "-o", str(tmp_path / "fig"), "--events", str(events_path)])
    assert args.func(args) == 0
    written = sorted(p.name for p in (tmp_path / "fig").glob("*.png"))
    assert written == ["run_damage.png", "run_friction.png", "run_slip_rate.png"]
    image = imread(tmp_path / "fig" / "run_slip_rate.png")
    assert image.shape[0] > 100 and image.std() > 0.05  # a picture, not a blank canvas


def test_cli_writes_catalogue_figures(tmp_path):
    events = _events(200)
    path = tmp_path / "cat.events.csv"
    write_catalog(events, path)
    args = _args([str(path), "-o", str(tmp_path)])
    assert args.func(args) == 0
    written = sorted(p.name for p in tmp_path.glob("*.png"))
    assert written == ["cat_fmd.png", "cat_interevent.png", "cat_scaling.png"]


def test_cli_writes_the_stacked_omori_figure(tmp_path, capsys):
    events = _families(8)
    events.attrs["units"] = column_units(events.columns)
    path = tmp_path / "fam.events.csv"
    write_catalog(events, path)
    args = _args([str(path), "-o", str(tmp_path), "--omori-window", "1e-6", "1e-3"])
    assert args.func(args) == 0
    assert (tmp_path / "fam_omori.png").is_file()
    args = _args([str(path), "-o", str(tmp_path), "--omori-window", "1e-3", "1e-6"])
    with pytest.raises(ValueError, match="--omori-window"):
        args.func(args)


def test_cli_rejects_unknown_files(tmp_path):
    target = tmp_path / "notes.txt"
    target.write_text("x")
    args = _args([str(target)])
    with pytest.raises(ValueError, match=r"cannot tell what 'notes\.txt' is"):
        args.func(args)
    args = _args([str(tmp_path / "missing.nc")])
    with pytest.raises(FileNotFoundError):
        args.func(args)


def test_spacetime_keeps_short_events_of_long_records():
    v = np.full((6000, 8), 1e-6)
    v[4321, 3] = 2.0  # one sample of one station
    ds = xr.Dataset(
        {"slip_rate": (("time", "x"), v)},
        coords={"time": np.arange(6000) * 1e-7, "x": np.arange(8) * 1e-3},
    )
    fig = plots.plot_slip_rate_spacetime(ds, max_columns=1000)
    image = np.asarray(fig.axes[0].collections[0].get_array()).reshape(8, -1)
    assert image.shape[1] <= 1000
    assert image.max() == pytest.approx(np.log10(2.0))
    assert np.argmax(image.max(axis=1)) == 3


def test_friction_history_marks_each_event_at_its_time_and_friction():
    t = np.linspace(0, 100e-6, 201)
    stage = (t > 10e-6).astype(float)
    strain = np.where(stage > 0, (t - 10e-6) * 100.0, 0.0)
    mu = 0.3 + 0.05 * np.sin(t / 7e-6)
    h = xr.Dataset({"axial_strain": ("time", strain), "friction_fault": ("time", mu),
                    "friction_apparent": ("time", mu - 0.02), "stage": ("time", stage)},
                   coords={"time": t})  # fmt: skip
    ev = pd.DataFrame({"t_hypo": [20e-6, 55e-6], "magnitude": [-6.0, -5.0]})
    fig = plots.plot_friction_history(h, ev)
    ax_e, ax_t = fig.axes[:2]
    assert ax_e.get_xlabel() == "axial strain ε1 [%]" and ax_t.get_xlabel() == "time [µs]"
    assert ax_t.get_ylabel() == "friction [1]"
    marks = ax_t.collections[0].get_offsets()
    np.testing.assert_allclose(marks[:, 0], [20.0, 55.0])
    np.testing.assert_allclose(marks[:, 1], np.interp(ev.t_hypo, t, mu))
    # both panels show the loading stage only
    assert ax_e.lines[0].get_xdata().min() > 0 and ax_t.lines[0].get_xdata().min() > 10.0
    with pytest.raises(ValueError, match="axial_strain"):
        plots.plot_friction_history(h.drop_vars("axial_strain"))


def test_damage_map_draws_every_grain_as_its_polygon_coloured_by_damage():
    from matplotlib.collections import PolyCollection

    squares = [
        np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float) + np.array([i, 0]) for i in range(3)
    ]
    vx = np.concatenate([s[:, 0] for s in squares]) * 1e-4
    vy = np.concatenate([s[:, 1] for s in squares]) * 1e-4
    g = xr.Dataset(
        {"vertex_offset": ("grain_plus_one", np.array([0, 4, 8, 12])),
         "vertex_x": (("snapshot", "vertex"), np.stack([vx, vx + 1e-5])),
         "vertex_y": (("snapshot", "vertex"), np.stack([vy, vy])),
         "damage": (("snapshot", "grain"), np.array([[0, 0, 0], [0.2, 1.0, 0.5]])),
         "snapshot_time": ("snapshot", np.array([0.0, 5e-5]))})  # fmt: skip
    fig = plots.plot_damage_map(g, (0, -1))
    panels = [ax for ax in fig.axes if ax.get_xlabel() == "x [mm]"]
    assert len(panels) == 2 and panels[0].get_ylabel() == "y [mm]"
    coll = next(c for c in panels[1].collections if isinstance(c, PolyCollection))
    assert len(coll.get_paths()) == 3
    np.testing.assert_allclose(coll.get_array(), [0.2, 1.0, 0.5])
    np.testing.assert_allclose(coll.get_paths()[1].vertices[:4, 0], [0.11, 0.21, 0.21, 0.11])
    assert panels[1].get_title() == "t = 50.0 µs"
    with pytest.raises(ValueError, match="vertex_offset"):
        plots.plot_damage_map(g.drop_vars("vertex_offset"))
