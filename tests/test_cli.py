"""The labquake command line: run (default pipeline), detect, help."""

import subprocess
import sys

import numpy as np
import pytest

from labquake.cli import main
from labquake.data_schema import open_run, read_catalog, validate_catalog, write_run

from .conftest import fault_dataset, write_catalog_unchecked


def test_run_synthetic_pipeline(tmp_path, capsys, monkeypatch):
    # `labquake run --synthetic`: outputs in ./labquake-run, checked against the truth
    monkeypatch.chdir(tmp_path)
    assert main(["run", "--synthetic"]) == 0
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
    assert "no sample reached" not in capsys.readouterr().err
    # a threshold above every sample: no event, and the record's fastest slip rate said
    assert main(["detect", str(run), "--threshold", "2.5", "-o", str(tmp_path / "none.csv")]) == 0
    text = capsys.readouterr()
    assert "0 events" in text.out
    assert "fastest slip rate searched is 1 m/s, below 2.5 m/s" in text.err
    assert read_catalog(tmp_path / "none.csv").attrs["record_peak_slip_rate"] == 1.0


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


HEAVY = ("numba", "obspy", "xarray", "scipy", "matplotlib", "numpy", "pandas", "h5py")


def _imported(argv):
    """Top-level modules a fresh interpreter imports to run ``argv`` (``python -X importtime``)."""
    out = subprocess.run([sys.executable, "-X", "importtime", *argv], capture_output=True,
                         text=True, check=True)  # fmt: skip
    names = {line.split("|")[-1].strip() for line in out.stderr.splitlines() if "|" in line}
    return out.stdout, {n.split(".")[0] for n in names}


def test_version_is_answered_without_the_heavy_imports():
    # through the console script: `labquake --version` took 4 s importing numba, ObsPy...
    from pathlib import Path

    import labquake

    script = Path(sys.executable).with_name("labquake")
    stdout, modules = _imported([str(script), "--version"])
    assert stdout == f"labquake {labquake.__version__}\n"
    assert not modules & set(HEAVY), modules & set(HEAVY)
    # `import labquake` alone imports none of them either; a subpackage comes on first use
    code = "import labquake, sys; print(labquake.__version__, 'labquake.catalog' in sys.modules)"
    stdout, modules = _imported(["-c", code])
    assert stdout.split() == [labquake.__version__, "False"]
    assert not modules & set(HEAVY), modules & set(HEAVY)
    code = "import labquake; print(labquake.catalog.detect_events.__name__, labquake.solver)"
    stdout, _ = _imported(["-c", code])
    assert stdout.startswith("detect_events <module 'labquake.solver'")


def test_a_command_s_help_imports_only_what_defines_it():
    # `labquake run --help` took 3.8 s: building the parser imported every subpackage's
    # command module (ObsPy, SciPy's statistics, numba's catalogue kernels) first
    from pathlib import Path

    script = Path(sys.executable).with_name("labquake")
    stdout, modules = _imported([str(script), "run", "--help"])
    assert stdout.startswith("usage: labquake run")
    assert not modules & set(HEAVY), modules & set(HEAVY)
    # a subpackage's command: its own module, not the catalogue's nor the statistics'
    code = ("import sys; from labquake.cli import build_parser; "
            "build_parser('simulate').parse_args(['simulate', 'demo', '-o', 'x.nc']); "
            "print(sorted(m for m in sys.modules if m.startswith('labquake.')"
            " and m.split('.')[1] in ('catalog', 'stats')))")  # fmt: skip
    stdout, modules = _imported(["-c", code])
    assert stdout.strip() == "[]" and "obspy" not in modules
    # --help lists every command
    proc = subprocess.run([str(script), "--help"], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    help_all = proc.stdout
    for command in ("run", "detect", "cluster", "export", "plot", "simulate", "bench",
                    "report", "sweep"):  # fmt: skip
        assert f"    {command}" in help_all, command


def test_bad_inputs_fail_early_and_clearly(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("")
    assert main(["run", "-o", str(afile)]) == 2
    assert "is a file; expected a folder" in capsys.readouterr().err
    assert main(["run", "--threshold", "-1", "-o", str(tmp_path / "r")]) == 2
    assert "expected a positive slip rate" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()  # refused before anything was written
    assert main(["run", "--t-end", "-1", "-o", str(tmp_path / "r")]) == 2
    assert "t_end" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
    assert main(["run", "--synthetic", "--threshold", "-1", "-o", str(tmp_path / "r")]) == 2
    assert main(["run", "--synthetic", "--t-end", "1e-5", "-o", str(tmp_path / "r")]) == 2
    assert "not to --synthetic" in capsys.readouterr().err
    # labquake run --set: the demo's keys, checked (name, value) before the folder is made
    assert main(["run", "--set", "grain_sise=25e-6", "-o", str(tmp_path / "r")]) == 2
    assert "grain_sise" in capsys.readouterr().err
    assert main(["run", "--set", "grain_size=-1", "-o", str(tmp_path / "r")]) == 2
    assert "scene key 'grain_size' is -1" in capsys.readouterr().err
    assert main(["run", "--set", "t_end=20e-6", "-o", str(tmp_path / "r")]) == 2
    assert "raise t_end or lower isotropic_duration" in capsys.readouterr().err
    assert main(["run", "--synthetic", "--set", "t_end=1e-5", "-o", str(tmp_path / "r")]) == 2
    assert "--set applies to the simulated demo's scene" in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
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


# The new-user bad inputs of issue 12, each through the installed console script: exit 2,
# one line on stderr that names the problem, no traceback, nothing written.
BAD_INPUTS = [
    (["run", "-o", "afile"], "labquake run: error: output folder 'afile' is a file"),
    (["run", "--threshold", "-1", "-o", "new"], "threshold is -1.0 m/s; expected a positive"),
    (["plot", "run.nc", "--mc", "1e308", "-o", "new"], "--mc is 1e+308; expected a magnitude"),
    (["plot", "run.nc", "--dpi", "100000", "-o", "new"], "--dpi is 100000; expected 10 to 1200"),
    (["detect", "run.nc", "--threshold", "0.1", "--merge-samples", "1000000000000", "-o",
      "new.csv"], "merge_samples is 1000000000000; expected at most the run's 30 samples"),
    (["detect", "run.nc", "--threshold", "0.1", "--block-rows", "0", "-o", "new.csv"],
     "block_rows must be a positive integer; got 0"),
    (["detect", "inf.nc", "--threshold", "0.1", "-o", "new.csv"],
     "'slip_rate' is inf at time index 7, station 3"),
    (["detect", "run.nc", "--threshold", "0.1", "-o", "new.parquet"],
     "pip install 'labquake[parquet]'"),  # with pyarrow hidden, below
    (["export", "dup.csv", "--format", "quakeml", "-o", "new.xml"],
     "event_id 1 appears 2 times (rows [1, 2])"),
    (["simulate", "triaxial", "-o", "new.nc", "--set", "grain_size=1e-7"], "6.05e+10 grains"),
    (["simulate", "triaxial", "-o", "afolder"], "output 'afolder' is a folder"),
    (["simulate", "triaxial", "-o", "afile/new.nc"], "cannot create the folder of 'afile/new.nc'"),
    (["simulate", "demo", "-o", "new.nc", "--set", "sigma3=true"], "'sigma3' is True; expected a"),
    (["simulate", "triaxial", "-o", "new.nc", "--set", "n_snapshots=-3"], "expected >= 1"),
    (["simulate", "triaxial", "-o", "new.nc", "--set", "name=123"], "'name' is 123; expected"),
    (["simulate", "triaxial", "-o", "new.nc", "--set", "isotropic_tolerance=-1"],
     "expected 0 <= isotropic_tolerance <= 1"),
    (["simulate", "triaxial", "-o", "new.nc", "--set", "gamma=5"], "expected 0 <= gamma <= 1"),
]  # fmt: skip


@pytest.fixture(scope="module")
def bad_input_folder(tmp_path_factory):
    import pandas as pd

    where = tmp_path_factory.mktemp("new-user")
    v = np.zeros((30, 10))
    v[5:9, 2:6] = 1.0
    write_run(fault_dataset(v), where / "run.nc")
    v[7, 3] = np.inf
    write_run(fault_dataset(v), where / "inf.nc")
    (where / "afile").write_text("")
    (where / "afolder").mkdir()
    rows = pd.DataFrame({"event_id": np.array([0, 1, 1], dtype=np.int64),
                         "t_hypo": [0.0, 1e-3, 1e-3], "magnitude": [1.0, 2.0, 2.0]})  # fmt: skip
    rows.attrs["units"] = {"event_id": "1", "t_hypo": "s", "magnitude": "1"}
    write_catalog_unchecked(rows, where / "dup.csv")  # a duplicated row
    # a pyarrow that is not installed, for the Parquet case
    (where / "no-pyarrow" / "pyarrow").mkdir(parents=True)
    (where / "no-pyarrow" / "pyarrow" / "__init__.py").write_text(
        "raise ModuleNotFoundError(\"No module named 'pyarrow'\", name='pyarrow')\n"
    )
    return where


@pytest.mark.parametrize(("argv", "message"), BAD_INPUTS, ids=[" ".join(a) for a, _ in BAD_INPUTS])
def test_new_user_bad_inputs_through_the_console_script(bad_input_folder, argv, message):
    import os
    from pathlib import Path

    before = sorted(p.name for p in bad_input_folder.iterdir())
    env = dict(os.environ)
    if argv[-1].endswith(".parquet"):
        env["PYTHONPATH"] = str(bad_input_folder / "no-pyarrow")
    script = Path(sys.executable).with_name("labquake")
    proc = subprocess.run([str(script), *argv], capture_output=True, text=True, env=env,
                          cwd=bad_input_folder, timeout=300)  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert proc.stdout == "" and "Traceback" not in proc.stderr, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith(f"labquake {argv[0]}: ")
    assert message in proc.stderr, proc.stderr
    assert sorted(p.name for p in bad_input_folder.iterdir()) == before  # nothing written


def test_all_nan_slip_rate_warns_through_the_console_script(tmp_path):
    from pathlib import Path

    write_run(fault_dataset(np.full((30, 10), np.nan)), tmp_path / "nan.nc")
    script = Path(sys.executable).with_name("labquake")
    proc = subprocess.run([str(script), "detect", "nan.nc", "--threshold", "0.1"],
                          capture_output=True, text=True, cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("0 events -> ")
    assert "UserWarning: variable 'slip_rate' is NaN everywhere" in proc.stderr


def test_bench_json_has_the_issue_keys_and_consistent_figures(capsys, monkeypatch):
    """``labquake bench --quick --json`` on smaller assemblies than the bench's (the figures'
    consistency does not depend on their sizes; the 1e4-grain timings took most of a
    minute and a half of the suite)."""
    import json

    from labquake.solver.tools import bench

    monkeypatch.setattr(bench, "QUICK_SIZES", (300, 1000))
    assert main(["bench", "--quick", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    for key in ("contact_updates_per_s", "contact_updates_per_s_2_threads", "speedup_2_threads",
                "bare_updates_per_s", "step_seconds", "fem_element_updates_per_s",
                "bytes_per_grain", "s45_projected_hours", "floor_updates_per_s",
                "time_step_study", "output_interval_study", "grain_size_study"):  # fmt: skip
        assert key in r, key
    assert set(r["step_seconds"]) == {"300", "1000"}
    assert r["ratio_to_bare"] == pytest.approx(r["contact_updates_per_s"]
                                               / r["bare_updates_per_s"], rel=1e-12)  # fmt: skip
    per_grain = [t / int(n) for n, t in r["step_seconds"].items()]
    assert r["step_per_grain_spread"] == pytest.approx(max(per_grain) / min(per_grain) - 1)
    # two threads timed where numba has two, in turn with one (the speed-up is the median
    # of the pairs' ratios, the 2-thread rate from the pairs' median; no speed is
    # asserted), said as None where it has one; quick skips the S45
    import numba

    if numba.config.NUMBA_NUM_THREADS >= 2:
        pairs = np.array(r["thread_pairs_seconds"])
        assert pairs.shape == (3, 2) and (pairs > 0).all()
        assert r["speedup_2_threads"] == pytest.approx(np.median(pairs[:, 0] / pairs[:, 1]))
        n_contacts = r["contact_updates_per_s"] * r["step_seconds"]["1000"]
        assert r["contact_updates_per_s_2_threads"] == pytest.approx(
            n_contacts / np.median(pairs[:, 1]), rel=1e-9
        )
    else:
        assert r["speedup_2_threads"] is None and r["thread_pairs_seconds"] is None
    assert r["s45_projected_hours"] is None
    assert 4 < r["contacts_per_grain"] < 30 and r["bytes_per_grain"] > 1000


def test_run_passes_its_scene_keys_to_the_demo(tmp_path, monkeypatch):
    """``labquake run --set KEY=VALUE`` (the README's finer demo) reaches the demo's scene,
    values read as TOML, beside --device."""
    from labquake import pipeline

    seen = {}

    def fake(out, **kw):
        seen.update(kw)
        raise KeyboardInterrupt  # (stops here: the pipeline is not what this checks)

    monkeypatch.setattr(pipeline, "run_demo", fake)
    argv = ["run", "-q", "--set", "grain_size=25e-6", "--set", "time_step=0.45e-9",
            "--set", 'fault_surface="flat"', "--device", "cpu", "-o", str(tmp_path / "r")]
    assert main(argv) == 130
    assert seen["overrides"] == {"grain_size": 25e-6, "time_step": 0.45e-9,
                                 "fault_surface": "flat", "device": "cpu"}  # fmt: skip
