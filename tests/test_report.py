"""``labquake report``: the table holds what labquake.stats computes on the same files, every
figure is drawn with its labels and written, and missing groups give 'not available' rows."""

import math
import re

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from matplotlib.image import imread

from labquake import report as rp
from labquake.cli import main
from labquake.data_schema import open_run, read_catalog, write_catalog, write_run

from .conftest import fault_dataset


def _var(dims, values, units, long_name):
    return (dims, np.asarray(values), {"units": units, "long_name": long_name})


def _tiny_run(path, sigma3=45e6, *, groups=("history", "interface", "grains"), seed=0):
    """A small run file with every group: a fault with three slip events (the largest over
    most of it), a friction history with a first peak and stick-slip, a damage band that
    widens, and a grain layer of square polygons."""
    rng = np.random.default_rng(seed)
    nt, nx = 300, 40
    t = np.arange(nt) * 1e-7
    x = 1e-4 + np.arange(nx) * 5e-5
    v = 0.05 + 0.02 * rng.random((nt, nx))
    for t0, n, x0, x1, peak in ((80, 4, 5, 12, 3.0), (240, 7, 20, 26, 4.0)):
        v[t0 : t0 + n, x0:x1] = peak
    for j in range(2, 38):  # the largest: a bilateral rupture from x[20]
        v[160 + abs(j - 20) // 3 : 172, j] = 8.0
    slip = np.cumsum(v, axis=0) * 1e-7
    sig = sigma3 * (1.3 + 0.05 * rng.standard_normal((nt, nx)))
    tau = 0.3 * sig * (1 + 0.1 * np.sin(x / 3e-4))[None, :] * (1 + 0.02 * rng.random((nt, 1)))
    tau[166:] *= 0.9  # the largest event drops the shear stress
    root = fault_dataset(v, t=t, x=x, tau=tau, loading_velocity=0.5, sigma3=sigma3,
                         fault_length=float(x[-1] - x[0]), scene="tiny",
                         config='name = "tiny"\nwidth = 0.002\nheight = 0.004\n'
                                'grain_size = 5e-05\nplate_velocity = 0.5\n')  # fmt: skip
    root["normal_stress"] = _var(("time", "x"), sig, "Pa", "normal stress")
    root["slip"] = _var(("time", "x"), slip, "m", "slip")
    out = {}
    th = np.arange(60) * 5e-7
    strain = np.clip(th - 3e-6, 0, None) * 200.0
    stage = (th >= 3e-6).astype(float)
    mu = np.where(strain < 0.004, 0.42 * strain / 0.004, 0.3 + 0.03 * np.sin(th * 3e6))
    if "history" in groups:
        s1 = sigma3 * (1 + 2.4 * mu)
        out["history"] = xr.Dataset(
            {"sigma1": _var("time", s1, "Pa", "axial stress"),
             "sigma3": _var("time", np.full(th.size, sigma3), "Pa", "confining stress"),
             "axial_strain": _var("time", strain, "1", "axial strain"),
             "friction_fault": _var("time", mu, "1", "fault friction"),
             "friction_apparent": _var("time", 0.95 * mu, "1", "apparent friction"),
             "broken_fraction": _var("time", np.linspace(0, 0.2, th.size), "1", "broken"),
             "stage": _var("time", stage, "1", "stage")},
            coords={"time": _var("time", th, "s", "time")},
        )  # fmt: skip
    ns = 12
    ts = np.linspace(0, 2.9e-5, ns)
    eps_s = np.clip(ts - 3e-6, 0, None) * 200.0
    if "interface" in groups:
        z = np.linspace(-2e-4, 2e-4, 33)
        width = 2e-5 + 3e-3 * eps_s
        damage = np.exp(-((z[None, :] / width[:, None]) ** 2))
        shear = 1e4 * np.exp(-((z[None, :] / (1e-5 + 0.5 * width[:, None])) ** 2))
        out["interface"] = xr.Dataset(
            {"damage_profile": _var(("snapshot", "z"), damage, "1", "damage"),
             "shear_rate_profile": _var(("snapshot", "z"), shear, "1/s", "shear rate"),
             "axial_strain": _var("snapshot", eps_s, "1", "axial strain"),
             "mean_slip": _var("snapshot", 1e-6 + 2e-3 * eps_s, "m", "mean slip")},
            coords={"snapshot_time": _var("snapshot", ts, "s", "time"),
                    "z": _var("z", z, "m", "across")},
        )  # fmt: skip
    if "grains" in groups:
        gx, gy = np.meshgrid(np.arange(10) * 5e-5, np.arange(4) * 5e-5)
        corners = np.array([[0, 0], [1, 0], [1, 1], [0, 1]]) * 5e-5
        vx = (gx.ravel()[:, None] + corners[None, :, 0]).ravel()
        vy = (gy.ravel()[:, None] + corners[None, :, 1]).ravel()
        ng = gx.size
        out["grains"] = xr.Dataset(
            {"x": _var(("snapshot", "grain"), np.tile(gx.ravel(), (ns, 1)), "m", "x"),
             "y": _var(("snapshot", "grain"), np.tile(gy.ravel(), (ns, 1)), "m", "y"),
             "damage": _var(("snapshot", "grain"),
                            np.linspace(0, 1, ns)[:, None] * rng.random(ng), "1", "damage"),
             "vertex_offset": _var("grain_plus_one", 4 * np.arange(ng + 1), "1", "offsets"),
             "vertex_x": _var(("snapshot", "vertex"), np.tile(vx, (ns, 1)), "m", "vertex x"),
             "vertex_y": _var(("snapshot", "vertex"), np.tile(vy, (ns, 1)), "m", "vertex y")},
            coords={"snapshot_time": _var("snapshot", ts, "s", "time")},
        )  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    write_run(root, path, groups=out)
    return path


# the axes labels each figure must carry (left to right, top to bottom; colour bars left out)
LABELS = {
    "friction": [("axial strain ε1 [%]", "friction [1]"), ("time [µs]", "friction [1]")],
    "stress_history": [("time [µs]", "stress [MPa]"), ("axial strain ε1 [%]", "σ1 [MPa]")],
    "slip_rate_spacetime": [("time [ms]", "position along the fault [mm]")],
    "damage_profile": [("time [ms]", "position across the interface [µm]")],
    "thickness_growth": [("axial strain ε1 [%]", "damage thickness T_D [µm]"),
                         ("mean slip U [µm]", "shear thickness T_S [µm]")],
    "damage_map": [("x [mm]", "y [mm]")],
    "frequency_magnitude": [("magnitude Mw", "number of events")],
    "scaling": [("duration [s]", "moment M0 [N m]"), ("extent [m]", "moment M0 [N m]"),
                ("moment M0 [N m]", "stress drop [Pa]")],
    "family_timelines": [("", "magnitude Mw"), ("time [µs]", "family (by first event)")],
}  # fmt: skip


def _plot_axes(fig):
    return [ax for ax in fig.axes if ax.get_label() != "<colorbar>"]


@pytest.fixture(scope="module")
def single(tmp_path_factory):
    where = tmp_path_factory.mktemp("report")
    path = _tiny_run(where / "tiny.nc")
    rep = rp.report(path, where / "out", keep_figures=True, dpi=60)  # detects at 5 x 0.5 m/s
    return path, rep


def test_every_figure_is_drawn_with_its_labels_and_written(single):
    _, rep = single
    figs, objects = rep.figures["tiny"], rep.figure_objects["tiny"]
    assert set(figs) == {name for name, _ in rp.FIGURES} == set(LABELS)
    for name, expected in LABELS.items():
        assert figs[name] == rep.out_dir / f"{name}.png", (name, figs[name])
        image = imread(figs[name])
        assert image.shape[0] > 100 and image.shape[1] > 100 and image.std() > 0, name
        axes = _plot_axes(objects[name])
        got = [(ax.get_xlabel(), ax.get_ylabel()) for ax in axes]
        for pair in expected:
            assert pair in got, (name, got)
    # the damage map draws polygons, not markers; the friction figure marks the events
    from matplotlib.collections import PolyCollection

    assert any(isinstance(c, PolyCollection) for c in _plot_axes(objects["damage_map"])[0]
               .collections)  # fmt: skip
    legend = [t.get_text() for t in _plot_axes(objects["friction"])[1].get_legend().get_texts()]
    assert "fault (Eq. 6)" in legend and "apparent (Eqs. 1–3)" in legend
    assert any(t.startswith("events (") for t in legend)
    # report.md links every figure by a relative path
    md = rep.markdown.read_text(encoding="utf-8")
    for name in LABELS:
        assert f"]({name}.png)" in md


def test_table_values_are_what_labquake_stats_computes(single):
    from labquake.catalog import catalogue_run
    from labquake.stats import (
        correlation_length,
        damage_rate,
        friction_summary,
        shear_thickness_rate,
        thickness_series,
        wear_rate,
    )

    path, rep = single
    values = rep.measurements[0].values
    history = open_run(path, group="history")
    peak, strain, (lo, hi) = friction_summary(history)
    assert (values["first_peak"], values["first_peak_strain"]) == (peak, strain)
    assert (values["stick_slip_low"], values["stick_slip_high"]) == (lo, hi)
    run = open_run(path)
    # the report catalogues a run as labquake run does: the one catalogue step
    events = catalogue_run(path)
    assert events.attrs["detection_stress_window"] == round(2e-6 / 1e-7)  # 0.1 us samples
    assert values["threshold"] == events.attrs["threshold"] >= 5 * 0.5
    assert values["n_events"] == len(events) == 3
    big = events.loc[events["moment"].idxmax()]
    for key, column in (("largest_slip_mean", "slip_mean"), ("largest_duration", "duration"),
                        ("largest_peak_slip_rate", "peak_slip_rate"),
                        ("largest_stress_drop", "stress_drop"),
                        ("largest_rupture_velocity", "rupture_velocity")):  # fmt: skip
        assert np.isfinite(values[key]) and values[key] == big[column], key
    assert values["magnitude_max"] == events["magnitude"].max()
    series = thickness_series(open_run(path, group="interface"))
    series = series[series["axial_strain"] > 0]
    assert values["damage_thickness"] == series["damage_thickness"].iloc[-1]
    assert values["damage_rate"] == damage_rate(series).rate
    assert values["shear_rate"] == shear_thickness_rate(series).rate
    assert values["wear_rate"] == wear_rate(series)
    assert values["damage_rate_per_sigma3"] == damage_rate(series).rate / 45e6
    late = run["time"].values >= run["time"].values[-1] - 0.2 * (run["time"].values[-1] - 3e-6)
    lengths = correlation_length(
        run["shear_stress"].values[late], run["normal_stress"].values[late], run["x"].values
    )
    assert values["correlation_length_late"] == np.median(lengths[np.isfinite(lengths)])
    # the CSV holds them in the display unit of each row, beside the paper's column
    table = pd.read_csv(rep.csv)
    assert list(table.columns) == ["key", "section", "quantity", "unit", "tiny", "paper",
                                   "source"]  # fmt: skip
    row = table.set_index("key")
    assert float(row.loc["largest_slip_mean", "tiny"]) == pytest.approx(1e6 * big["slip_mean"],
                                                                        rel=1e-12)  # fmt: skip
    assert float(row.loc["sigma3", "tiny"]) == 45.0
    assert row.loc["wear_rate", "paper"] == rp.PAPER["wear_rate"].paper == "≈ 4000"
    assert row.loc["sample_size", "tiny"] == "2 × 4"


def test_paper_table_is_one_documented_table():
    keys = [r.key for r in rp.PAPER_VALUES]
    assert len(keys) == len(set(keys))
    for r in rp.PAPER_VALUES:
        assert r.source and r.paper, r.key
        # a number where the paper gives one, and the text says so where it does not
        if r.low is None:
            assert r.high is None
        else:
            assert r.low <= r.high
    assert rp.PAPER["largest_slip_mean"].low == 25.0
    assert rp.PAPER["largest_peak_slip_rate"].low == 10.0
    assert rp.PAPER["largest_duration"].low == 10.0
    assert "not given" in rp.PAPER["largest_rupture_velocity"].paper


def test_missing_groups_are_not_available_rows(tmp_path, capsys):
    path = _tiny_run(tmp_path / "bare.nc", groups=())
    events = tmp_path / "bare.events.csv"
    from labquake.catalog import detect_events

    write_catalog(detect_events(open_run(path), 2.5), events)
    assert main(["report", str(path), "--events", str(events), "-o", str(tmp_path / "o")]) == 0
    text = capsys.readouterr().out
    table = pd.read_csv(tmp_path / "o" / "report.csv").set_index("key")
    for key in ("first_peak", "stick_slip_low", "strain_rate", "broken_fraction"):
        assert table.loc[key, "bare"].startswith("not available: "), key
        assert "history" in table.loc[key, "bare"]
    for key in ("damage_thickness", "wear_rate"):
        assert "interface" in table.loc[key, "bare"]
    assert float(table.loc["n_events", "bare"]) == 3
    assert "not available" in text and "Traceback" not in text
    md = (tmp_path / "o" / "report.md").read_text(encoding="utf-8")
    for name in ("friction", "damage_map", "damage_profile", "stress_history"):
        assert f"* {name}: not available: " in md
    assert (tmp_path / "o" / "slip_rate_spacetime.png").stat().st_size > 0


def test_clear_errors(tmp_path, capsys):
    assert main(["report", str(tmp_path / "nope.nc"), "-o", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err
    bad = tmp_path / "bad.nc"
    xr.Dataset({"a": ("t", np.zeros(3), {"units": "1", "long_name": "a"})}).to_netcdf(
        bad, engine="h5netcdf")  # fmt: skip
    assert main(["report", str(bad), "-o", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "labquake report: error:" in err and "Traceback" not in err
    run = _tiny_run(tmp_path / "r.nc", groups=())
    assert main(["report", str(run), str(run), "--events", "x.csv", "-o", str(tmp_path)]) == 2
    assert "one per run" in capsys.readouterr().err


def test_a_catalogue_of_another_run_is_refused_before_any_output(tmp_path, capsys):
    from labquake.catalog import detect_events

    path = _tiny_run(tmp_path / "run.nc", groups=())
    events = detect_events(open_run(path), 2.5)
    assert len(events) == 3
    later = events.copy()
    later[["t_start", "t_hypo", "t_end"]] += 1.0  # a catalogue of a longer run
    write_catalog(later, tmp_path / "later.csv")
    out = tmp_path / "o"
    assert main(["report", str(path), "--events", str(tmp_path / "later.csv"), "-o",
                 str(out)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert err == (
        f"labquake report: error: catalogue {str(tmp_path / 'later.csv')!r}: event 0 has "
        f"t_start = {later['t_start'][0]:.6g} s (and 2 more events), outside the record of "
        "the run file 'run.nc' (time = 0 to 2.99e-05 s); expected the catalogue of this run "
        "(labquake detect run.nc), or none to detect its events\n"
    )
    assert not out.exists()
    # the same check on a catalogue given as a table, and along the fault
    aside = events.copy()
    aside.loc[1, ["x_min", "x_hypo", "x_max"]] += 0.01
    with pytest.raises(ValueError, match=r"catalogue \(a DataFrame\): event 1 has x_min = "
                       r"[\d.e-]+ m, outside the record of the run file 'run.nc' \(x = 0.0001 "
                       r"to 0.00205 m\)"):  # fmt: skip
        rp.measure(path, aside)
    assert not out.exists()
    # the run's own catalogue, to the last sample and station: measured
    m = rp.measure(path, events)
    assert m.values["n_events"] == 3
    rp.close(m)


def test_several_runs_side_by_side_with_trends(tmp_path):
    a = _tiny_run(tmp_path / "s45" / "run.nc", 45e6)
    b = _tiny_run(tmp_path / "s90" / "run.nc", 90e6, seed=1)
    events = []
    for p in (a, b):
        from labquake.catalog import cluster_events, detect_events

        e = p.with_suffix(".events.csv")
        write_catalog(cluster_events(detect_events(open_run(p), 2.5)), e)
        events.append(e)
    rep = rp.report([a, b], tmp_path / "out", events=events, keep_figures=True, dpi=60)
    assert [m.label for m in rep.measurements] == ["s45/run", "s90/run"]
    table = pd.read_csv(rep.csv).set_index("key")
    assert float(table.loc["sigma3", "s45/run"]) == 45.0
    assert float(table.loc["sigma3", "s90/run"]) == 90.0
    assert read_catalog(events[0]).shape[0] == float(table.loc["n_events", "s45/run"])
    for label in ("s45/run", "s90/run"):
        folder = tmp_path / "out" / label.replace("/", "_")
        assert (folder / "friction.png").stat().st_size > 0
    fig = rep.figure_objects["trends"]["trends"]
    axes = _plot_axes(fig)
    assert [ax.get_xlabel() for ax in axes] == ["σ3 [MPa]"] * 6
    assert {ax.get_ylabel() for ax in axes} >= {
        "first friction peak (Eq. 6) [1]",
        "dT_D/dε1 [µm/µstrain]",
        "dT_S/dU [1]",
    }
    first = axes[0].get_lines()[0].get_ydata()
    assert np.allclose(first, [rep.measurements[0].values["first_peak"],
                               rep.measurements[1].values["first_peak"]])  # fmt: skip
    assert imread(tmp_path / "out" / "trends.png").std() > 0
    md = rep.markdown.read_text(encoding="utf-8")
    assert "](trends.png)" in md and "](s45_run/friction.png)" in md
    assert math.isfinite(rep.seconds["total"])


def test_an_earlier_report_is_replaced_only_when_asked_and_wholly(tmp_path, capsys, monkeypatch):
    """A folder holding a report: refused without --overwrite (nothing changed); with it
    none of the earlier report's figures stays beside the new one's; a report that fails
    leaves the earlier one as it was, with no temporary file."""
    from labquake.catalog import cluster_events, detect_events

    full = _tiny_run(tmp_path / "full.nc")
    events = tmp_path / "full.events.csv"
    write_catalog(cluster_events(detect_events(open_run(full), 2.5)), events)
    out = tmp_path / "o"
    assert main(["report", str(full), "--events", str(events), "-o", str(out)]) == 0
    first = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert {"friction.png", "damage_map.png", "report.md"} <= set(first)
    bare = _tiny_run(tmp_path / "bare.nc", groups=())
    capsys.readouterr()
    assert main(["report", str(bare), "-o", str(out)]) == 2
    err = capsys.readouterr().err
    assert "holds an earlier report: " in err and "pass --overwrite" in err
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == first
    # a report that fails once its figures are drawn: the earlier one untouched
    monkeypatch.setattr(rp, "_markdown", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        rp.report(bare, out)
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == first
    assert not list(out.glob("*.partial")) and not list(out.glob(".report*"))
    monkeypatch.undo()
    assert main(["report", str(bare), "-o", str(out), "--overwrite"]) == 0
    names = {p.name for p in out.iterdir() if p.is_file()}
    # bare has no history nor grains: those figures of the full run are gone
    assert not {"friction.png", "stress_history.png", "damage_map.png"} & names
    assert {"slip_rate_spacetime.png", "report.csv", "report.md"} <= names
    assert "bare" in (out / "report.csv").read_text()


@pytest.mark.parametrize("labels, message", [
    (["..", "x"], "label '..' cannot name the folder"),
    (["p/q", "p_q"], "labels 'p/q' and 'p_q' would share the folder 'p_q'"),
    (["unit", "x"], "label 'unit' is a column of the report's table"),
    (["x", "paper"], "label 'paper' is a column of the report's table"),
    # (Report.figures' key of the runs together: the run's own figures would be lost)
    (["campaign", "x"], "label 'campaign' names the figures of the runs together"),
    (["x", "trends"], "label 'trends' names the figures of the runs together"),
])  # fmt: skip
def test_labels_that_would_write_outside_or_share_a_folder_are_refused(tmp_path, labels,
                                                                       message):  # fmt: skip
    a = _tiny_run(tmp_path / "a.nc", groups=())
    b = _tiny_run(tmp_path / "b.nc", groups=(), seed=1)
    with pytest.raises(ValueError, match=re.escape(message)):
        rp.report([a, b], tmp_path / "o", labels=labels)
    assert not (tmp_path / "o").exists()


def test_a_run_file_named_as_a_column_of_the_table_keeps_its_own_column(tmp_path):
    """``paper.nc``'s default label, its stem, was the table's ``paper`` column: the run's
    values replaced the paper's (or, as ``unit``, the units), with no column of its own
    and no word.  Such a run is labelled by its file name."""
    import pandas as pd

    path = _tiny_run(tmp_path / "paper.nc", groups=())
    rp.report(path, tmp_path / "o", dpi=40)
    table = pd.read_csv(tmp_path / "o" / "report.csv")
    assert list(table.columns) == ["key", "section", "quantity", "unit", "paper.nc", "paper",
                                   "source"]  # fmt: skip
    assert table["paper"].notna().sum() > 5


def test_a_run_that_ends_before_its_loading_stage_gives_no_loading_stage_values(tmp_path):
    """A run stopped in its confinement (every history row of stage 0) was measured over
    all its rows as if they were the loading stage: a strain rate and a final strain of 0
    were reported as the loading stage's.  They are "not available", saying why."""
    path = _tiny_run(tmp_path / "a.nc", groups=("history",))
    root = xr.open_dataset(path, engine="h5netcdf").load()
    history = xr.open_dataset(path, engine="h5netcdf", group="history").load()
    history["stage"][:] = 0.0
    write_run(root, tmp_path / "iso.nc", groups={"history": history})
    m = rp.measure(tmp_path / "iso.nc", threshold=2.5)
    for key in ("strain_rate", "final_axial_strain"):
        value = m.display(key)
        assert isinstance(value, rp.NotAvailable), (key, value)
        assert "before its loading stage" in str(value)


def test_a_shear_band_that_thins_as_the_fault_slips_gives_no_wear_rate(tmp_path):
    """A negative dT_S/dU (the band thinning, or a mean slip that barely moves on the
    mature stage) printed as a wear rate of -1.4e6 µm/m beside the paper's ≈ 4000: it is no
    wear; the rows say so, with the fitted slope."""
    import h5py

    from labquake.stats import shear_thickness_rate, thickness_series

    path = _tiny_run(tmp_path / "thin.nc")
    with h5py.File(path, "a") as f:  # the band's profiles in reverse order: it thins
        profile = f["interface/shear_rate_profile"]
        profile[...] = profile[...][::-1]
    with open_run(path, group="interface") as interface:
        series = thickness_series(interface)
    fit = shear_thickness_rate(series[series["axial_strain"] > 0])
    assert fit.rate < 0
    m = rp.measure(path)
    try:
        for key in ("shear_rate", "wear_rate"):
            v = m.values[key]
            assert isinstance(v, rp.NotAvailable), (key, v)
            assert "the shear thickness falls as the fault slips" in v.reason
            assert f"dT_S/dU = {fit.rate:.3g}" in v.reason
        assert isinstance(m.values["shear_thickness"], float)  # (the thickness itself stands)
    finally:
        rp.close(m)
