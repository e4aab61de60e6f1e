"""``labquake cluster`` / ``labquake export`` registration functions, end to end."""

import argparse

import numpy as np
import pandas as pd
import pytest

from labquake.catalog._cli_families import add_cluster_parser, add_export_parser
from labquake.catalog.cluster import cluster_events
from labquake.catalog.quakeml import read_quakeml
from labquake.catalog.sequences import family_sequence
from labquake.data_schema import read_catalog, write_catalog

TRUTH = ["family_id", "role", "parent_id"]


def run(argv):
    parser = argparse.ArgumentParser(prog="labquake")
    sub = parser.add_subparsers(dest="command", required=True)
    add_cluster_parser(sub)
    add_export_parser(sub)
    args = parser.parse_args(argv)
    return args.func(args)


@pytest.fixture
def events_csv(tmp_path):
    ev = family_sequence(40, seed=6).drop(columns=TRUTH)
    ev.attrs["time_origin"] = "2024-01-02T03:04:05.123456789Z"
    return write_catalog(ev, tmp_path / "events.csv"), ev


def test_cluster_command_matches_library(events_csv, tmp_path, capsys):
    path, ev = events_csv
    out = tmp_path / "families.csv"
    assert run(["cluster", str(path), "-o", str(out), "--distance", "rupture"]) == 0
    got = read_catalog(out)
    want = cluster_events(read_catalog(path), distance="rupture")
    for c in ("family_id", "role", "parent_id", "nearest_id", "eta"):
        np.testing.assert_array_equal(got[c].to_numpy(), want[c].to_numpy())
    assert got.attrs["units"]["parent_id"] == "1"
    text = capsys.readouterr().out
    assert f"{len(ev)} events" in text and "eta0 =" in text


def test_cluster_window_command(events_csv, tmp_path):
    path, _ = events_csv
    out = tmp_path / "w.parquet"
    argv = ["cluster", str(path), "-o", str(out), "--method", "window"]
    argv += ["--window-time", "2e-3", "--window-space", "4e-3", "--window-magnitude", "-7"]
    assert run(argv) == 0
    got = read_catalog(out)
    want = cluster_events(
        read_catalog(path),
        method="window",
        window_time=2e-3,
        window_space=4e-3,
        window_magnitude=-7.0,
    )
    np.testing.assert_array_equal(got["family_id"], want["family_id"])
    with pytest.raises(ValueError, match="--eta0 applies to the nearest-neighbour"):
        run([*argv, "--eta0", "1.0"])
    with pytest.raises(ValueError, match="--window-time needs --method window"):
        run(["cluster", str(path), "--window-time", "1e-3"])


@pytest.mark.parametrize(
    "fmt, name", [("quakeml", "out.xml"), ("csv", "out.csv"), ("parquet", "out.parquet")]
)
def test_export_command_round_trips(events_csv, tmp_path, fmt, name):
    path, _ = events_csv
    families = tmp_path / "families.csv"
    run(["cluster", str(path), "-o", str(families)])
    src = read_catalog(families)
    out = tmp_path / name
    assert run(["export", str(families), "--format", fmt, "-o", str(out)]) == 0
    back = read_quakeml(out) if fmt == "quakeml" else read_catalog(out)
    pd.testing.assert_frame_equal(back, src, check_exact=True)
    assert back.attrs["units"] == src.attrs["units"]
    assert back.attrs["time_origin"] == "2024-01-02T03:04:05.123456789Z"


def test_export_reads_quakeml_and_overrides_time_origin(events_csv, tmp_path):
    path, ev = events_csv
    xml = tmp_path / "a.xml"
    run(["export", str(path), "--format", "quakeml", "-o", str(xml)])
    out = tmp_path / "b.xml"
    origin = "2030-06-01T00:00:00Z"
    run(["export", str(xml), "--format", "quakeml", "-o", str(out), "--time-origin", origin])
    from labquake.catalog.quakeml import read_quakeml_catalog

    cat = read_quakeml_catalog(out)
    from obspy import UTCDateTime

    assert cat[0].origins[0].time - UTCDateTime(origin) == pytest.approx(
        ev["t_hypo"].iloc[0], abs=1e-9
    )


def test_unknown_suffix_is_explained(tmp_path):
    bad = tmp_path / "events.txt"
    bad.write_text("x")
    with pytest.raises(ValueError, match="cannot tell the catalogue format"):
        run(["cluster", str(bad)])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        run(["cluster", str(tmp_path / "none.csv")])
