"""The labquake command line: run (default pipeline), detect, help."""

import subprocess
import sys

import numpy as np
import pytest

from labquake.cli import main
from labquake.data_schema import open_run, read_catalog, validate_catalog, write_run

from .conftest import fault_dataset


def test_run_default_pipeline(tmp_path, capsys, monkeypatch):
    # literally `labquake run`: no arguments, outputs in ./labquake-run
    monkeypatch.chdir(tmp_path)
    assert main(["run"]) == 0
    (tmp_path / "labquake-run").rename(tmp_path / "out")
    text = capsys.readouterr().out
    assert "recall / precision      1.000 / 1.000" in text
    ev = read_catalog(tmp_path / "out" / "events.csv")
    validate_catalog(ev)
    truth = read_catalog(tmp_path / "out" / "truth.csv")
    assert len(ev) == len(truth) > 50
    ds = open_run(tmp_path / "out" / "run.nc")
    assert ds.attrs["scene"] == "synthetic-gr-sequence"
    assert "seed = 20201" in ds.attrs["config"]
    # families and QuakeML: the catalogue opens in ObsPy with one event per row
    from obspy import read_events

    assert set(ev["role"]) <= {"mainshock", "foreshock", "aftershock", "isolated"}
    assert (ev["role"] == "mainshock").sum() > 5
    cat = read_events(str(tmp_path / "out" / "events.xml"))
    assert len(cat) == len(ev)
    # the Gutenberg-Richter slope of the sequence (b = 1) is recovered within 2 sigma
    b, b_std = (float(v) for v in text.split("b-value")[1].split("(")[0].split("±"))
    assert abs(b - 1.0) <= 2 * b_std
    for name in ("frequency_magnitude.png", "slip_rate_spacetime.png"):
        assert (tmp_path / "out" / name).stat().st_size > 10_000


def test_detect_command(tmp_path, capsys):
    v = np.zeros((30, 10))
    v[5:9, 2:6] = 1.0
    v[20:22, 7:9] = 1.0
    run = tmp_path / "r.nc"
    write_run(fault_dataset(v), run)
    out = tmp_path / "ev.parquet"
    assert main(["detect", str(run), "--threshold", "0.5", "-o", str(out)]) == 0
    assert "2 events" in capsys.readouterr().out
    ev = read_catalog(out)
    assert ev.n_samples.tolist() == [16, 4]


def test_detect_bad_input_is_a_clear_error(tmp_path, capsys):
    assert main(["detect", str(tmp_path / "missing.nc"), "--threshold", "1"]) == 2
    assert "does not exist" in capsys.readouterr().err
    run = tmp_path / "r.nc"
    write_run(fault_dataset(np.zeros((3, 3))), run)
    assert main(["detect", str(run), "--threshold", "-1"]) == 2
    assert "threshold must be a positive" in capsys.readouterr().err


@pytest.mark.parametrize("cmd", [[], ["run"], ["detect"]])
def test_help_everywhere(cmd):
    out = subprocess.run(
        [sys.executable, "-m", "labquake.cli", *cmd, "--help"], capture_output=True, text=True
    )
    assert out.returncode == 0 and "usage: labquake" in out.stdout


def test_run_accepts_synthetic_the_contract_flag_for_the_ground_truth_sequence():
    from labquake.cli import build_parser

    assert build_parser().parse_args(["run", "--synthetic"]).synthetic is True
    assert build_parser().parse_args(["run"]).synthetic is False


def test_version_and_lazy_subpackages(capsys):
    import labquake
    from labquake.cli import main

    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip() == f"labquake {labquake.__version__}"
    assert labquake.catalog.detect_events is not None and labquake.stats.b_value is not None
    with pytest.raises(AttributeError, match="no attribute 'catalogue'"):
        _ = labquake.catalogue


def test_bad_inputs_fail_early_and_clearly(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["run", "-o", str(afile)]) == 2
    assert "is a file; expected a folder" in capsys.readouterr().err
    assert main(["run", "--threshold", "-1", "-o", str(tmp_path / "r")]) == 2
    assert "expected a positive slip rate" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # refused before anything was written
    assert main(["simulate", "triaxial", "-o", str(tmp_path / "x.nc"),
                 "--set", "grain_size=1e-7"]) == 2  # fmt: skip
    assert "6.05e+10 grains" in capsys.readouterr().err
    assert main(["simulate", "triaxial", "-o", str(tmp_path)]) == 2
    assert "is a folder" in capsys.readouterr().err


def test_plot_and_detect_arguments_are_checked_before_work(tmp_path, capsys):
    run = tmp_path / "run.nc"
    write_run(fault_dataset(np.zeros((30, 10))), run)
    for argv, message in (
        (["plot", str(run), "--dpi", "100000", "-o", str(tmp_path)], "--dpi is 100000"),
        (["plot", str(run), "--mc", "1e308", "-o", str(tmp_path)], "--mc is 1e+308"),
        (["detect", str(run), "--threshold", "0.1", "--merge-samples", "1000000000000"],
         "merge_samples is 1000000000000; expected at most the run's 30 samples"),
        (["detect", str(run), "--threshold", "0.1", "--block-rows", "0"], "block_rows"),
    ):  # fmt: skip
        assert main(argv) == 2, argv
        assert message in capsys.readouterr().err
