"""Run-file and catalogue schema: round trips, validation errors that name what is wrong."""

import subprocess
import sys

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from labquake.data_schema import (
    SchemaError,
    column_units,
    empty_catalog,
    open_run,
    read_catalog,
    time_weights,
    validate_catalog,
    validate_run,
    write_catalog,
    write_run,
)

from .conftest import fault_dataset


def _history(n=5):
    t = np.linspace(0, 1e-3, n)
    return xr.Dataset(
        {
            "sigma1": (
                "time",
                np.linspace(1e8, 2e8, n),
                {"units": "Pa", "long_name": "axial stress"},
            )
        },
        coords={"time": ("time", t, {"units": "s", "long_name": "time"})},
    )


def test_round_trip_float32_and_groups(tmp_path):
    rng = np.random.default_rng(0)
    v = rng.random((64, 9)).astype(np.float32)
    ds = fault_dataset(v, time_origin="2024-05-01T12:00:00Z")
    path = tmp_path / "run.nc"
    write_run(ds, path, groups={"history": _history()})
    back = open_run(path)
    assert back["slip_rate"].dtype == np.float32
    np.testing.assert_array_equal(back["slip_rate"].values, v)
    assert back.attrs["time_origin"] == "2024-05-01T12:00:00Z"
    hist = open_run(path, group="history")
    np.testing.assert_array_equal(hist["sigma1"].values, np.linspace(1e8, 2e8, 5))
    assert not (tmp_path / "run.nc.partial").exists()


def test_file_is_chunked_and_compressed(tmp_path):
    import h5py

    path = tmp_path / "run.nc"
    write_run(fault_dataset(np.zeros((5000, 100))), path, chunk_bytes=1 << 16)
    with h5py.File(path) as f:
        assert f["slip_rate"].compression == "gzip"
        # chunks span whole rows of stations, and about chunk_bytes
        assert f["slip_rate"].chunks == (81, 100)


def test_opens_with_plain_xarray_without_labquake(tmp_path):
    path = tmp_path / "run.nc"
    write_run(fault_dataset(np.ones((10, 4))), path, groups={"history": _history()})
    code = (
        "import sys; sys.modules['labquake'] = None\n"
        "import xarray as xr\n"
        f"ds = xr.open_dataset({str(path)!r}, engine='h5netcdf')\n"
        f"h = xr.open_dataset({str(path)!r}, engine='h5netcdf', group='history')\n"
        "print(ds['slip_rate'].attrs['units'], float(ds['slip_rate'].sum()), h.sizes['time'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["m/s", "40.0", "5"]


@pytest.mark.parametrize(
    ("mutate", "match"),
    [
        (
            lambda ds: ds["slip_rate"].attrs.update(units="mm/s"),
            r"'slip_rate' has units 'mm/s'; expected 'm/s'",
        ),
        (lambda ds: ds.attrs.pop("shear_modulus"), r"attribute 'shear_modulus' is missing"),
        (lambda ds: ds.attrs.update(shear_modulus=-1.0), r"'shear_modulus' is -1.0"),
        (lambda ds: ds.attrs.update(schema_version="2"), r"'schema_version' is '2'; expected '1'"),
        (lambda ds: ds.attrs.update(time_origin="yesterday"), r"'time_origin' is 'yesterday'"),
        (lambda ds: ds.attrs.update(time_origin="now"), r"'time_origin' is 'now'"),
        (lambda ds: ds.attrs.update(time_origin="2024-01-01"), r"'time_origin' is '2024-01-01'"),
        (lambda ds: ds["slip_rate"].attrs.pop("long_name"), r"'slip_rate' has no 'long_name'"),
    ],
)
def test_validation_names_the_problem(mutate, match):
    ds = fault_dataset(np.zeros((4, 3)))
    mutate(ds)
    with pytest.raises(SchemaError, match=match):
        validate_run(ds)


def test_non_monotonic_and_nan_coordinates():
    with pytest.raises(
        SchemaError, match=r"'time' is not strictly increasing: time\[1\]=0.2 then time\[2\]=0.2"
    ):
        validate_run(fault_dataset(np.zeros((3, 2)), t=[0.1, 0.2, 0.2]))
    with pytest.raises(SchemaError, match=r"'x' is not strictly increasing"):
        validate_run(fault_dataset(np.zeros((3, 2)), x=[1.0, 0.0]))
    with pytest.raises(SchemaError, match=r"'x' has non-finite value nan at index 1"):
        validate_run(fault_dataset(np.zeros((3, 2)), x=[0.0, np.nan]))


def test_wrong_dims_and_dtype():
    ds = fault_dataset(np.zeros((3, 2)))
    bad = ds.assign(slip_rate=ds["slip_rate"].T)
    with pytest.raises(
        SchemaError, match=r"'slip_rate' has dims \('x', 'time'\); expected \('time', 'x'\)"
    ):
        validate_run(bad)
    bad = ds.assign(slip_rate=ds["slip_rate"].astype(np.int32))
    with pytest.raises(SchemaError, match=r"dtype int32; expected float32 or float64"):
        validate_run(bad)
    # float16 holds 3 significant digits (a slip rate of 1.0005 m/s is 1.0): refused
    bad = ds.assign(slip_rate=ds["slip_rate"].astype(np.float16))
    with pytest.raises(SchemaError, match=r"'slip_rate' has dtype float16; expected float32"):
        validate_run(bad)
    validate_run(ds.assign(slip_rate=ds["slip_rate"].astype(np.float32)))


def test_missing_slip_rate_when_fault_present():
    ds = fault_dataset(np.zeros((3, 2))).drop_vars("slip_rate")
    with pytest.raises(SchemaError, match=r"required variable 'slip_rate' is missing"):
        validate_run(ds)


def test_run_without_fault_is_valid_but_not_detectable(tmp_path):
    from labquake.catalog import detect_events

    ds = xr.Dataset(attrs={"schema_version": "1", "source": "t", "shear_modulus": 1e9,
                           "out_of_plane_width": 1.0})  # fmt: skip
    validate_run(ds)
    with pytest.raises(SchemaError, match=r"no fault: variable 'slip_rate'"):
        detect_events(ds, 1.0)


def test_group_validation():
    h = _history()
    h["sigma1"].attrs["units"] = "MPa"
    with pytest.raises(
        SchemaError, match=r"group 'history': variable 'sigma1' has units 'MPa'; expected 'Pa'"
    ):
        validate_run(h, group="history")
    with pytest.raises(SchemaError, match=r"unknown group 'histories'"):
        validate_run(h, group="histories")


def _refuses_missing_and_junk_files(opener, tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        opener(tmp_path / "nope.nc")
    junk = tmp_path / "junk.nc"
    junk.write_text("not a netcdf file")
    with pytest.raises(SchemaError, match="not a readable netCDF-4/HDF5 run file"):
        opener(junk)


def test_open_run_errors(tmp_path):
    _refuses_missing_and_junk_files(open_run, tmp_path)
    path = tmp_path / "run.nc"
    write_run(fault_dataset(np.zeros((3, 2))), path)
    with pytest.raises(SchemaError, match="no group 'grains'"):
        open_run(path, group="grains")


def _grains(n_snap=3, n_grain=4):
    rng = np.random.default_rng(2)

    def var(values, units, long_name):
        return (("snapshot", "grain"), values, {"units": units, "long_name": long_name})

    return xr.Dataset(
        {"x": var(rng.random((n_snap, n_grain)) * 1e-3, "m", "grain centroid x"),
         "y": var(rng.random((n_snap, n_grain)) * 1e-3, "m", "grain centroid y"),
         "damage": var(rng.random((n_snap, n_grain)), "1", "grain relative damage")},
        coords={"snapshot_time": ("snapshot", np.arange(n_snap) * 1e-4,
                                  {"units": "s", "long_name": "time of the snapshot"})},
    )  # fmt: skip


def test_open_run_tree_aligns_the_groups_that_open_datatree_refuses(tmp_path):
    from labquake.data_schema import open_run_tree

    v = np.random.default_rng(0).random((64, 9))
    path = tmp_path / "run.nc"
    write_run(fault_dataset(v), path, groups={"history": _history(), "grains": _grains()})
    # the root's time (64 station samples) is not the history's (5): xarray refuses the file
    with pytest.raises(ValueError, match="group '/history' is not aligned with its parents"):
        xr.open_datatree(path, engine="h5netcdf")
    with open_run_tree(path) as tree:
        assert set(tree.children) == {"history", "grains"}
        root, history, grains = tree["/"], tree["history"], tree["grains"]
        np.testing.assert_array_equal(root["slip_rate"].values, v)
        assert root["slip_rate"].dims == ("time", "x") and root.sizes["time"] == 64
        # history on its own time, named history_time in the tree, and said so
        assert history["sigma1"].dims == ("history_time",)
        assert history.attrs["renamed"] == '{"time": "history_time"}'
        with open_run(path, group="history") as h:
            np.testing.assert_array_equal(history["history_time"].values, h["time"].values)
            np.testing.assert_array_equal(history["sigma1"].values, h["sigma1"].values)
            assert history["history_time"].attrs == h["time"].attrs  # units, long_name
        # the grain centroids' x, which the root's station coordinate x would hide, and y
        # with it
        assert grains.attrs["renamed"] == '{"x": "grains_x", "y": "grains_y"}'
        assert "y" not in grains.variables and grains["grains_y"].attrs["units"] == "m"
        assert grains["grains_x"].dims == ("snapshot", "grain")
        assert grains["grains_x"].attrs["units"] == "m"
        assert grains["grains_y"].dims == ("snapshot", "grain")
        assert "renamed" not in root.attrs
    # the file is the file: open_run reads it as before, unchanged
    assert open_run(path, group="grains")["x"].dims == ("snapshot", "grain")


def test_open_run_tree_errors_name_the_file(tmp_path):
    from labquake.data_schema import open_run_tree

    _refuses_missing_and_junk_files(open_run_tree, tmp_path)
    path = tmp_path / "run.nc"
    history = _history()
    history["sigma1"].attrs["units"] = "MPa"
    write_run(fault_dataset(np.zeros((3, 2))), path)
    xr.Dataset({"sigma1": history["sigma1"]}).to_netcdf(path, mode="a", group="history",
                                                        engine="h5netcdf")  # fmt: skip
    with pytest.raises(SchemaError, match=r"run.nc: group 'history': variable 'sigma1' has "
                       r"units 'MPa'; expected 'Pa'"):  # fmt: skip
        open_run_tree(path)
    with open_run_tree(path, validate=False) as tree:
        assert tree["history"]["sigma1"].attrs["units"] == "MPa"


def test_time_weights_are_tributary():
    t = np.array([0.0, 1.0, 3.0, 6.0])
    np.testing.assert_allclose(time_weights(t), [0.5, 1.5, 2.5, 1.5])
    assert time_weights(t).sum() == pytest.approx(t[-1] - t[0])


def _catalogue(n=4):
    ev = empty_catalog()
    ev = pd.concat([ev, pd.DataFrame({c: np.zeros(n) for c in ev.columns})], ignore_index=True)
    ev = ev.astype(empty_catalog().dtypes.to_dict())
    ev["event_id"] = np.arange(n)
    ev["t_start"] = np.sort(np.random.default_rng(1).random(n)) * 1e-3
    ev["t_end"] = ev["t_start"] + 1e-6 / 3
    ev["duration"] = ev["t_end"] - ev["t_start"]
    ev["t_hypo"] = ev["t_start"] + 1e-7
    ev["x_min"], ev["x_hypo"], ev["x_max"] = 1e-4, 2e-4, 5e-4
    ev["extent"] = ev["x_max"] - ev["x_min"]
    ev["moment"] = np.pi * 10.0 ** np.arange(n)
    ev["magnitude"] = (2.0 / 3.0) * (np.log10(ev["moment"]) - 9.1)
    ev["truncated"] = [True, False] * (n // 2)
    ev["truncated_by"] = ["record end", "none"] * (n // 2)
    ev.attrs["units"] = empty_catalog().attrs["units"]
    ev.attrs["threshold"] = 0.1
    return ev


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_catalogue_round_trip_exact(tmp_path, suffix):
    ev = _catalogue()
    validate_catalog(ev)
    path = write_catalog(ev, tmp_path / f"events{suffix}")
    back = read_catalog(path)
    pd.testing.assert_frame_equal(back, ev, check_exact=True)
    assert back.attrs["units"]["moment"] == "N m"
    assert back.attrs["threshold"] == 0.1
    validate_catalog(back)


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_a_user_s_own_columns_come_back_with_their_dtypes_and_texts(tmp_path, suffix):
    """Columns the schema does not know: text that looks like a number or a missing value
    ("007", "1e3", "NA", "null") stays text, float32 and int32 stay so (CSV re-read them as
    float64 7.0, 1000.0, NaN and a float32's shortest digits as another float64); a missing
    text is missing.  The CSV header's record of those dtypes is not an attribute."""
    if suffix == ".parquet":
        pytest.importorskip("pyarrow")
    ev = _catalogue()
    ev["sample_id"] = pd.Series(["007", "1e3", "NA", None], dtype=object)
    ev["note"] = pd.Series(["null", "nan", "a, b", "None"], dtype=object)
    ev["x32"] = (ev["x_hypo"] / 7).astype(np.float32)
    ev["k32"] = np.arange(4, dtype=np.int32)
    path = write_catalog(ev, tmp_path / f"events{suffix}")
    back = read_catalog(path)
    assert list(back["sample_id"].iloc[:3]) == ["007", "1e3", "NA"]
    assert pd.isna(back["sample_id"].iloc[3])
    assert list(back["note"]) == ["null", "nan", "a, b", "None"]
    assert back["x32"].dtype == np.float32 and back["k32"].dtype == np.int32
    np.testing.assert_array_equal(back["x32"].to_numpy(), ev["x32"].to_numpy())
    for name in ev.columns[: len(_catalogue().columns)]:
        pd.testing.assert_series_equal(back[name], ev[name], check_exact=True)
    assert "csv_dtypes" not in back.attrs
    # the schema's number columns still read pandas' missing spellings as NaN
    text = path.read_text() if suffix == ".csv" else None
    if text is not None:
        lines = text.splitlines()
        header = lines[2].split(",")
        row = lines[3].split(",")
        row[header.index("stress_drop")] = "NaN"
        lines[3] = ",".join(row)
        path.write_text("\n".join(lines) + "\n")
        assert np.isnan(read_catalog(path)["stress_drop"].iloc[0])


def test_two_catalogues_joined_by_cat_are_refused_naming_the_line(tmp_path):
    a = write_catalog(_catalogue(), tmp_path / "a.csv")
    text = a.read_text()
    lines = text.splitlines(keepends=True)  # 2 header lines, the column row, 4 events
    assert len(lines) == 7
    joined = tmp_path / "ab.csv"
    joined.write_text(text + text)  # cat a.csv a.csv > ab.csv
    repeated = tmp_path / "repeated.csv"  # a column header row inside the table
    repeated.write_text("".join([*lines[:5], lines[2], *lines[5:]]))
    empty_first = tmp_path / "empty_first.csv"  # an empty catalogue, then a full one
    empty_first.write_text("".join(lines[:3]) + text)
    cases = [(joined, 8, "a second labquake header line"),
             (repeated, 6, "the column header row again"),
             (empty_first, 4, "a second labquake header line")]  # fmt: skip
    for path, line, what in cases:
        with pytest.raises(SchemaError) as info:
            read_catalog(path)
        message = str(info.value)
        assert message.startswith(f"{path.name}: line {line} is {what}: the file looks like "
                                  "two catalogues joined (cat a.csv b.csv)"), message  # fmt: skip
        assert "pandas.concat" in message and "\n" not in message
    pd.testing.assert_frame_equal(read_catalog(a), _catalogue())  # one catalogue: read as ever


def test_catalogue_validation_errors():
    ev = _catalogue()
    bad = ev.drop(columns="moment")
    bad.attrs = ev.attrs
    with pytest.raises(SchemaError, match=r"missing column\(s\) \['moment'\]"):
        validate_catalog(bad)
    bad = ev.copy()
    bad.attrs = {"units": {**ev.attrs["units"], "moment": "dyn cm"}}
    with pytest.raises(SchemaError, match=r"'moment' has units 'dyn cm'.*expected 'N m'"):
        validate_catalog(bad)
    bad = ev.iloc[::-1].reset_index(drop=True)
    bad["event_id"] = np.arange(len(bad))
    bad.attrs = ev.attrs
    with pytest.raises(SchemaError, match=r"ordered by 't_start'"):
        validate_catalog(bad)


@pytest.mark.parametrize("change, message", [
    ({"magnitude": "moment"}, r"event_id 0: 'magnitude' = 3\.14\d* but the moment 3\.14\d* N "
                              r"m is Mw -5\.73523; expected the moment magnitude .* \(4 "
                              r"events in all\)"),
    ({"moment": -1.0}, r"event_id 0: 'moment' = -1\.0 N m; expected a finite value >= 0"),
    ({"moment": np.inf}, r"event_id 0: 'moment' = inf N m; expected a finite value >= 0"),
    ({"magnitude": np.nan}, r"event_id 0: 'magnitude' is nan but the moment 3\.14\d* N m is "
                            r"Mw -5\.73523; expected its moment magnitude"),
    ({"extent": 0.4}, r"event_id 0: 'extent' = 0\.4 m but x_max - x_min = 0\.0004 m"),
    ({"slip_mean": 1e-6}, r"event_id 0: 'slip_max' = 0\.0 m is below 'slip_mean' = 1e-06 m"),
    ({"peak_slip_rate": -2.0}, r"event_id 0: 'peak_slip_rate' = -2\.0 m/s; expected a finite "
                               r"value >= 0"),
    ({"x_min": 1e-3}, r"event_id 0: 'x_max' = 0\.0005 m is below 'x_min' = 0\.001 m"),
    ({"t_start": np.nan}, r"event_id 0: 't_start' is nan; expected a finite value"),
    ({"duration": 1.0}, r"event_id 0: 'duration' = 1\.0 s but t_end - t_start = 3\.3\d*e-07 s"),
    ({"t_hypo": 2.0}, r"event_id 0: 't_hypo' = 2\.0 s is outside its \[t_start, t_end\]"),
    ({"x_hypo": 0.0}, r"event_id 0: 'x_hypo' = 0\.0 m is outside its \[x_min, x_max\] = "
                      r"\[0\.0001, 0\.0005\] m"),
])  # fmt: skip
def test_columns_that_contradict_each_other_are_refused_naming_the_event(change, message):
    ev = _catalogue()
    (name, value), = change.items()
    ev.loc[0 if value != "moment" else slice(None), name] = (
        ev["moment"] if value == "moment" else value
    )
    with pytest.raises(SchemaError, match=message):
        validate_catalog(ev)


@pytest.mark.parametrize("parents, message", [
    ([-1, 0, 0, -1], None),
    ([-1, 7, 0, -1], r"event_id 1: 'parent_id' = 7 names no event of the catalogue"),
    ([-1, 1, 0, -1], r"event_id 1: 'parent_id' = 1 names the event itself"),
    ([-1, 0, 0, 0], r"event_id 3: 'parent_id' = 0 names an event of family 0, not of its own "
                    r"family 3"),
])  # fmt: skip
def test_a_family_tree_whose_parents_are_not_events_of_the_family_is_refused(parents, message):
    ev = _catalogue()
    ev["family_id"] = np.array([0, 0, 0, 3], np.int64)
    ev["role"] = ["mainshock", "aftershock", "aftershock", "isolated"]
    ev["parent_id"] = np.array(parents, np.int64)
    ev.attrs["units"] = column_units(ev.columns)
    if message is None:
        validate_catalog(ev, families=True)
        return
    with pytest.raises(SchemaError, match=message + r"; expected -1 or the event_id of its"):
        validate_catalog(ev, families=True)


def test_unknown_catalogue_format(tmp_path):
    with pytest.raises(ValueError, match=r"format 'xml'.*expected 'csv' or 'parquet'"):
        write_catalog(_catalogue(), tmp_path / "events.xml")


def test_parquet_without_pyarrow_names_the_extra(tmp_path, monkeypatch):
    import builtins

    import pandas as pd

    from labquake.data_schema import write_catalog

    real_import = builtins.__import__

    def no_pyarrow(name, *args, **kwargs):
        if name.startswith("pyarrow"):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_pyarrow)
    events = pd.DataFrame({"event_id": [0], "t_hypo": [0.1]})
    with pytest.raises(ModuleNotFoundError, match=r"labquake\[parquet\]"):
        write_catalog(events, tmp_path / "c.parquet")


@pytest.mark.parametrize("key, value, expected", [
    ("loading_velocity", -1e-6, "a finite number >= 0"),
    ("loading_velocity", float("nan"), "a finite number >= 0"),
    ("loading_velocity", "fast", "a finite number >= 0"),
    ("sigma3", -45e6, "a finite number >= 0"),
    ("fault_length", 0.0, "a positive finite number"),
    ("p_wave_speed", -5000.0, "a positive finite number"),
    ("s_wave_speed", 0.0, "a positive finite number"),
])  # fmt: skip
def test_the_run_attributes_that_statistics_read_are_checked(key, value, expected):
    """A negative loading velocity made every station "unlocked", a zero or negative P-wave
    speed every rupture speed "unresolved": refused, naming the attribute."""
    ds = fault_dataset(np.zeros((5, 3)), **{key: value})
    with pytest.raises(SchemaError, match=rf"attribute '{key}' is .*; expected {expected}"):
        validate_run(ds)


@pytest.mark.parametrize("key, value", [("p_wave_speed", 6.0), ("out_of_plane_width", 5.0)])
def test_a_wave_speed_or_width_in_another_unit_is_warned_about(key, value):
    """6 km/s given as 6 made every rupture speed unresolved; a 5 mm width given as 5 made
    the moments 1000 times too large."""
    with pytest.warns(UserWarning, match=rf"attribute '{key}' is {value!r} .* is it in "
                                         r"another unit\?"):  # fmt: skip
        validate_run(fault_dataset(np.zeros((5, 3)), **{key: value}))


@pytest.mark.parametrize(
    "name, unit, expected",
    [("shear_stress_applied", "MPa", "Pa"), ("normal_stress_applied", "MPa", "Pa"),
     ("stage", "s", "1"), ("broken_fraction", "%", "1"), ("fault_angle", "rad", "deg"),
     ("load_point_displacement", "mm", "m")],
)  # fmt: skip
def test_history_variables_the_library_reads_are_checked_for_units(name, unit, expected):
    """The statistics read these as SI (the direct-shear scene's applied stresses over its
    normal stress, the loading stage's start): a file holding them in another unit is
    refused, naming the variable and the unit expected, not read 1e6 off."""
    t = ("time", np.arange(4.0), {"units": "s", "long_name": "time"})
    good = xr.Dataset({name: ("time", np.ones(4), {"units": expected, "long_name": name})},
                      coords={"time": t})  # fmt: skip
    validate_run(good, group="history")
    if name == "stage":  # (a stage may be stored as an integer or a flag, as readers take it)
        for dtype in (np.int8, np.int64, bool):
            validate_run(good.assign(stage=good["stage"].astype(dtype)), group="history")
    bad = good.copy()
    bad[name].attrs["units"] = unit
    with pytest.raises(SchemaError, match=rf"'{name}' has units '{unit}'; expected '{expected}'"):
        validate_run(bad, group="history")


def test_the_fault_angle_and_a_faultless_root_s_time_are_checked():
    """``fault_angle_deg`` enters the friction of Eqs. 1-3: one outside 0..90 deg is
    refused, one that looks like radians (1.047) warned of.  A root group without a fault
    returned before its ``time`` was checked: a decreasing time passed."""
    ds = fault_dataset(np.zeros((3, 2)))
    for bad in (90.0, -5.0, np.nan, "sixty"):
        with pytest.raises(SchemaError, match=rf"'fault_angle_deg' is {bad!r}; expected the"):
            validate_run(ds.assign_attrs(fault_angle_deg=bad))
    with pytest.warns(UserWarning, match=r"is it in radians \(60 deg\)"):
        validate_run(ds.assign_attrs(fault_angle_deg=np.pi / 3))
    validate_run(ds.assign_attrs(fault_angle_deg=60.0))
    validate_run(ds.assign_attrs(fault_angle_deg=0.0))  # a direct-shear run's
    root = xr.Dataset(coords={"time": ("time", [0.0, 2.0, 1.0], {"units": "s", "long_name": "t"})},
                      attrs=dict(ds.attrs))  # fmt: skip
    with pytest.raises(SchemaError, match="coordinate 'time' is not strictly increasing"):
        validate_run(root)
    with pytest.raises(SchemaError, match=r"'time' has units 'ms'; expected 's'"):
        validate_run(root.assign_coords(time=("time", [0.0, 1.0, 2.0], {"units": "ms",
                                                                      "long_name": "t"})))


def test_truncated_by_is_text_and_agrees_with_truncated():
    ev = _catalogue()
    validate_catalog(ev)
    bad = ev.copy()
    bad.loc[1, "truncated_by"] = "last station"  # (event 1 is not truncated)
    with pytest.raises(SchemaError, match=r"'truncated_by' = 'last station' but 'truncated' "
                                          r"= False"):  # fmt: skip
        validate_catalog(bad)
    numeric = ev.copy()
    numeric["truncated_by"] = np.zeros(len(ev))
    with pytest.raises(SchemaError, match="column 'truncated_by' has dtype float64; expected "
                                          "strings"):  # fmt: skip
        validate_catalog(numeric)


def test_the_flags_line_counts_causes_and_skips_a_missing_one():
    from labquake.catalog import catalogue_flags

    ev = _catalogue()
    ev["truncated_by"] = ["record end, last station", "none", np.nan, "none"]
    assert catalogue_flags(ev)["truncated_by"] == {"record end": 1, "last station": 1}
