"""``labquake cluster`` / ``labquake export`` registration functions, end to end (and the
export of other tools' QuakeML through the console script)."""

import argparse
import subprocess
import sys
from pathlib import Path

import numpy as np
import obspy
import pandas as pd
import pytest
from obspy.io.quakeml.core import _validate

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


def test_export_refuses_a_format_the_output_suffix_contradicts(events_csv, tmp_path):
    path, _ = events_csv
    cases = (("csv", "CSV", "out.xml", "QuakeML", "quakeml", "out.csv"),
             ("quakeml", "QuakeML", "out.csv", "CSV", "csv", "out.xml"),
             ("parquet", "Parquet", "out.csv", "CSV", "csv", "out.parquet"))  # fmt: skip
    for fmt, writes, name, named, other, fix in cases:
        out = tmp_path / name
        with pytest.raises(ValueError) as info:
            run(["export", str(path), "--format", fmt, "-o", str(out)])
        assert str(info.value) == (
            f"-o {str(out)!r} has the suffix of a {named} file, but --format {fmt} writes "
            f"{writes}: name it {fix!r}, or give --format {other}"
        )
        assert not out.exists()
    # a suffix of no catalogue format: --format decides
    assert run(["export", str(path), "--format", "csv", "-o", str(tmp_path / "out.txt")]) == 0
    assert (tmp_path / "out.txt").read_text().startswith("# labquake catalogue")


def test_unknown_suffix_is_explained(tmp_path):
    bad = tmp_path / "events.txt"
    bad.write_text("x")
    with pytest.raises(ValueError, match="cannot tell the catalogue format"):
        run(["cluster", str(bad)])
    with pytest.raises(FileNotFoundError, match="does not exist"):
        run(["cluster", str(tmp_path / "none.csv")])


def _labquake(*args, cwd):
    """The installed ``labquake`` console script."""
    script = Path(sys.executable).with_name("labquake")
    return subprocess.run([str(script), *args], capture_output=True, text=True, cwd=cwd)


def _refused_for_invalid_ids(proc, command):
    """One line, exit 2, nothing on stdout, naming the first invalid id and the count."""
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.count("\n") == 1 and "Traceback" not in proc.stderr
    assert proc.stderr.startswith(
        f"labquake {command}: error: 'origin_id' at row 0 is 'smi:orig2', not a QuakeML "
        "resource identifier"
    )
    assert "3 identifiers of the catalogue are not" in proc.stderr


def test_export_of_quakeml_with_invalid_ids_through_the_console_script(tmp_path):
    # ObsPy's own test file: origin, magnitude and focal mechanism ids without authority
    src = Path(obspy.__file__).parent / "io/quakeml/tests/data/preferred.xml"
    # validated by default: refused, one line naming the first and the count, no file
    proc = _labquake("export", str(src), "--format", "quakeml", "-o", "a.xml", cwd=tmp_path)
    _refused_for_invalid_ids(proc, "export")
    assert "--rewrite-ids" in proc.stderr and "--no-validate" in proc.stderr
    assert "validate=False" not in proc.stderr  # the CLI's words, not the API's
    assert not (tmp_path / "a.xml").exists()
    # --no-validate: written unchanged, one warning that counts the invalid ids
    proc = _labquake("export", str(src), "--format", "quakeml", "-o", "b.xml", "--no-validate",
                     cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout == "1 events -> b.xml (quakeml)\n"
    assert proc.stderr == (
        "labquake export: warning: not validated, and ObsPy's QuakeML schema refuses the file: "
        "3 resource identifiers are not valid QuakeML (the first: 'smi:orig2', 'origin_id' at "
        "row 0) and 4 more identifiers of the ObsPy objects kept from the file read are not "
        "valid QuakeML (the first: 'smi:fm1', at catalog.events[0].focal_mechanisms[0]."
        "resource_id); written unchanged\n"
    )
    back = read_quakeml(tmp_path / "b.xml")
    assert back["origin_id"].tolist() == ["smi:orig2"] and not _validate(str(tmp_path / "b.xml"))
    # --rewrite-ids: valid QuakeML, the originals kept beside the new ids
    proc = _labquake("export", str(src), "--format", "quakeml", "-o", "c.xml", "--rewrite-ids",
                     cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0 and proc.stderr == ""
    assert proc.stdout.startswith("3 resource identifiers were not valid QuakeML: rewritten")
    assert _validate(str(tmp_path / "c.xml")) is True
    fixed = read_quakeml(tmp_path / "c.xml")
    assert fixed[["origin_id", "magnitude_id", "focal_mechanism_id"]].iloc[0].tolist() == [
        "smi:local/orig2", "smi:local/mag2", "smi:local/fm2"]  # fmt: skip
    assert fixed["origin_id_original"].tolist() == ["smi:orig2"]
    # CSV and Parquet are not validated: --no-validate there is a mistake, said so
    proc = _labquake("export", str(src), "--format", "csv", "-o", "d.csv", "--no-validate",
                     cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2 and "--no-validate applies to --format quakeml" in proc.stderr
    assert not (tmp_path / "d.csv").exists()


def test_cluster_rewrites_invalid_ids_or_refuses_them_before_clustering(tmp_path, monkeypatch):
    src = Path(obspy.__file__).parent / "io/quakeml/tests/data/preferred.xml"
    # a QuakeML output: refused in one line that names the option, before any clustering
    proc = _labquake("cluster", str(src), "-o", "a.xml", cwd=tmp_path)
    _refused_for_invalid_ids(proc, "cluster")
    assert proc.stderr.rstrip().endswith(
        "--rewrite-ids replaces them with valid smi:local/ ones "
        "(the originals kept in <column>_original columns)"
    )
    assert "rewrite_invalid_ids()" not in proc.stderr and "validate=False" not in proc.stderr
    assert not (tmp_path / "a.xml").exists()
    import labquake.catalog.cluster as cluster_module

    def never(*args, **kwargs):
        raise AssertionError("clustered before the ids were checked")

    with monkeypatch.context() as m:
        m.setattr(cluster_module, "cluster_events", never)
        with pytest.raises(ValueError, match="--rewrite-ids replaces them"):
            run(["cluster", str(src), "-o", str(tmp_path / "b.xml")])
    # --rewrite-ids: valid QuakeML with the families, the originals kept
    proc = _labquake("cluster", str(src), "-o", "c.xml", "--rewrite-ids", cwd=tmp_path)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    first, second = proc.stdout.splitlines()
    assert first.startswith("3 resource identifiers were not valid QuakeML: rewritten")
    assert second.startswith("1 events, 0 families") and second.endswith("-> c.xml")
    assert _validate(str(tmp_path / "c.xml")) is True
    fixed = read_quakeml(tmp_path / "c.xml")
    assert fixed["origin_id"].tolist() == ["smi:local/orig2"]
    assert fixed["origin_id_original"].tolist() == ["smi:orig2"]
    assert fixed["role"].tolist() == ["isolated"]
    # a CSV output needs no valid ids: written as read
    proc = _labquake("cluster", str(src), "-o", "d.csv", cwd=tmp_path)
    assert proc.returncode == 0 and read_catalog(tmp_path / "d.csv")["origin_id"].tolist() == [
        "smi:orig2"]  # fmt: skip
    # the option is in the command's help
    proc = _labquake("cluster", "--help", cwd=tmp_path)
    assert "--rewrite-ids" in proc.stdout and "smi:local/" in proc.stdout


def test_export_of_origins_without_position(tmp_path, capsys):
    # positions the schema needs: --no-validate writes them empty, --rewrite-ids is no help
    src = Path(obspy.__file__).parent / "io/iaspei/tests/data/ipe202409sel_ims.xml"
    out = str(tmp_path / "a.xml")
    with pytest.raises(ValueError, match=r"'latitude' is nan \(not given\) at row 0") as info:
        run(["export", str(src), "--format", "quakeml", "-o", out, "--rewrite-ids"])
    assert "--no-validate writes the file anyway" in str(info.value)
    assert "--rewrite-ids" not in str(info.value)
    assert run(["export", str(src), "--format", "quakeml", "-o", out, "--no-validate"]) == 0
    assert "1 origin has no latitude or longitude" in capsys.readouterr().err
