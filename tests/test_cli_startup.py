"""``--help``, a bad argument, a missing input file or an unwritable output path is answered
before the heavy modules are imported: through the installed console script, for every
command.

Each case runs the console script twice in a fresh interpreter: once under
``python -X importtime``, whose report says deterministically which modules were imported
(the primary check: none of HEAVY by the time the message is printed), and once plainly,
timed (a secondary, generous bound that a loaded machine still meets: the heavy imports
took 1.3-3 s before the arguments were looked at).  The message is one line naming the
problem (argparse's own errors: their usage, then one line), the exit status 2 (0 for
``--help``), and nothing is written.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

SCRIPT = Path(sys.executable).with_name("labquake")
# what an argument error must not wait for (numba and llvmlite alone take ~0.5 s)
HEAVY = frozenset({
    "numba", "llvmlite", "scipy", "xarray", "pandas", "obspy", "matplotlib", "h5py",
    "h5netcdf", "netCDF4", "dask", "distributed", "tqdm", "pyarrow", "lxml", "sklearn",
})  # fmt: skip
# ... nor, except where noted, NumPy (the top-level parser and `labquake report` import
# labquake.report, which imports NumPy, ~0.1 s)
NUMPY_OK = {"report", None}
WALL_LIMIT = 1.5  # [s]


def _folder(where: Path) -> Path:
    """Inputs that exist (their contents are never read before the errors under test)."""
    for name in ("run.nc", "events.csv", "events.txt", "notes.txt", "afile", "campaign.toml"):
        (where / name).write_text("not read\n")
    (where / "afolder").mkdir()
    return where


# (argv, exit status, text of the message's line)
HELP = [
    ([], 2, "labquake: error: the following arguments are required: COMMAND"),
    (["nosuchcmd"], 2, "labquake: error: argument COMMAND: invalid choice: 'nosuchcmd'"),
    (["--help"], 0, "usage: labquake [-h]"),
]
COMMANDS = ("run", "detect", "cluster", "export", "plot", "simulate", "bench", "report", "sweep")
HELP += [([command, "--help"], 0, f"usage: labquake {command} ") for command in COMMANDS]
ERRORS = [
    # run
    (["run", "--threshold", "-1"], "threshold is -1.0 m/s; expected a positive slip rate"),
    (["run", "--t-end", "0"], "scene key 't_end' is 0.0; expected > 0"),
    (["run", "--t-end", "nan"], "scene key 't_end' is nan; expected a finite number"),
    (["run", "--synthetic", "--t-end", "1e-5"], "--t-end applies to the simulated demo"),
    (["run", "-o", "afile"], "output folder 'afile' is a file; expected a folder"),
    (["run", "-o", "afile/sub"], "cannot create the output folder 'afile/sub': [Errno 20]"),
    (["run", "--seed", "x"], "argument --seed: invalid int value: 'x'"),
    # detect
    (["detect", "missing.nc"], "run file 'missing.nc' does not exist"),
    (["detect", "missing.nc", "--threshold", "1"], "run file 'missing.nc' does not exist"),
    (["detect", "afolder"], "run file 'afolder' is a folder; expected a netCDF-4 file"),
    (["detect", "run.nc", "--threshold", "-1"],
     "threshold must be a positive finite slip rate [m/s]; got -1.0"),
    (["detect", "run.nc", "--threshold", "0.1", "--threshold-off", "1"],
     "threshold_off must satisfy 0 <= threshold_off <= threshold=0.1 [m/s]; got 1.0"),
    (["detect", "run.nc", "--threshold", "0.1", "--block-rows", "0"],
     "block_rows must be a positive integer; got 0"),
    (["detect", "run.nc", "--min-samples", "0"], "min_samples must be a positive integer; got 0"),
    (["detect", "run.nc", "--merge-samples", "-1"],
     "merge_samples must be a non-negative integer; got -1"),
    (["detect", "run.nc", "--min-duration", "inf"],
     "min_duration must be a non-negative number (SI); got inf"),
    (["detect", "run.nc", "-o", "nodir/ev.csv"],
     "-o 'nodir/ev.csv': the folder 'nodir' does not exist"),
    (["detect", "run.nc", "-o", "ev.txt"], "-o 'ev.txt': catalogue format 'txt' is not supported"),
    (["detect", "run.nc", "-o", "afolder"], "-o 'afolder' is a folder; expected a file path"),
    (["detect", "run.nc", "--connectivity", "3"], "argument --connectivity: invalid choice: 3"),
    # cluster
    (["cluster", "missing.csv"], "catalogue file 'missing.csv' does not exist"),
    (["cluster", "events.txt"], "cannot tell the catalogue format of 'events.txt'"),
    (["cluster", "events.csv", "--q", "2"], "--q is 2.0; expected 0 <= q <= 1"),
    (["cluster", "events.csv", "--b", "-1"], "--b is -1.0; expected a finite value >= 0"),
    (["cluster", "events.csv", "--eta0", "0"], "--eta0 is 0.0; expected a finite value > 0"),
    (["cluster", "events.csv", "--d-f", "nan"], "--d-f is nan; expected a finite value > 0"),
    (["cluster", "events.csv", "--window-time", "1e-3"], "--window-time needs --method window"),
    (["cluster", "events.csv", "--method", "window", "--eta0", "1"],
     "--eta0 applies to the nearest-neighbour method"),
    (["cluster", "events.csv", "--method", "window", "--window-time", "1e-3"],
     "--method window needs --window-space, --window-magnitude"),
    (["cluster", "events.csv", "--method", "window", "--window-time", "0", "--window-space",
      "1e-3", "--window-magnitude", "-6"], "--window-time is 0.0; expected a finite value > 0"),
    (["cluster", "events.csv", "-o", "fam.txt"], "cannot tell the catalogue format of 'fam.txt'"),
    (["cluster", "events.csv", "-o", "afile/fam.csv"],
     "-o 'afile/fam.csv': 'afile' is not a folder"),
    (["cluster", "events.csv", "--bogus"], "unrecognized arguments: --bogus"),
    # export
    (["export", "missing.csv", "--format", "quakeml", "-o", "out.xml"],
     "catalogue file 'missing.csv' does not exist"),
    (["export", "events.csv", "--format", "csv", "-o", "out.csv", "--no-validate"],
     "--no-validate applies to --format quakeml"),
    (["export", "events.csv", "--format", "quakeml", "-o", "out.xml", "--time-origin", "noon"],
     "--time-origin is 'noon'; expected an ISO-8601 instant"),
    (["export", "events.csv", "--format", "quakeml", "-o", "nodir/out.xml"],
     "-o 'nodir/out.xml': the folder 'nodir' does not exist"),
    (["export", "events.csv", "--format", "kml", "-o", "out.kml"],
     "argument --format: invalid choice: 'kml'"),
    (["export", "events.csv"], "the following arguments are required: --format, -o/--out"),
    # plot
    (["plot", "missing.nc"], "'missing.nc' does not exist"),
    (["plot", "run.nc", "--dpi", "100000"], "--dpi is 100000; expected 10 to 1200"),
    (["plot", "run.nc", "--mc", "1e308"], "--mc is 1e+308; expected a magnitude"),
    (["plot", "run.nc", "--delta-m", "0"], "--delta-m is 0.0; expected a bin width in (0, 1]"),
    (["plot", "run.nc", "--omori-window", "2", "1"], "--omori-window is [2.0, 1.0]"),
    (["plot", "notes.txt"], "cannot tell what 'notes.txt' is from its suffix '.txt'"),
    (["plot", "run.nc", "-o", "afile"], "-o/--out 'afile' is a file; expected a folder"),
    (["plot", "run.nc", "--events", "missing.csv"], "catalogue file 'missing.csv' does not exist"),
    # simulate (its messages have no "error:")
    (["simulate", "nosuchscene", "-o", "x.nc"],
     "scene 'nosuchscene' is neither a bundled scene ['demo'"),
    (["simulate", "demoo", "-o", "x.nc"], "nor a file; did you mean 'demo'?"),
    (["simulate", "demo"], "expected SCENE and -o RUN.nc (or --resume RUN.nc)"),
    (["simulate", "demo", "-o", "x.nc", "--set", "sigma3"], "--set 'sigma3': expected key=value"),
    (["simulate", "demo", "-o", "afolder"], "output 'afolder' is a folder; expected a run file"),
    (["simulate", "demo", "-o", "afile/x.nc"],
     "cannot create the folder of 'afile/x.nc': [Errno 17] File exists: 'afile'"),
    (["simulate", "--resume", "missing.nc"],
     "run file 'missing.nc' does not exist: nothing to resume"),
    (["simulate", "demo", "--resume", "run.nc"], "--resume continues a run file's own scene"),
    (["simulate", "demo", "-o", "x.nc", "--stop-at", "soon"],
     "argument --stop-at: invalid float value: 'soon'"),
    # bench
    (["bench", "--bogus"], "labquake bench: error: unrecognized arguments: --bogus"),
    (["bench", "--quick=yes"], "argument --quick: ignored explicit argument 'yes'"),
    # report
    (["report", "missing.nc"], "run file 'missing.nc' does not exist"),
    (["report", "run.nc", "--dpi", "5"], "--dpi is 5; expected 10 to 1200"),
    (["report", "run.nc", "--events", "missing.csv"], "catalogue 'missing.csv' does not exist"),
    (["report", "run.nc", "run.nc", "--events", "events.csv"], "give one per run"),
    (["report", "run.nc", "-o", "afile"], "output folder 'afile' is a file"),
    # sweep
    (["sweep", "missing.toml", "-o", "out"], "campaign file 'missing.toml' does not exist"),
    (["sweep", "campaign.toml", "-o", "afile"], "afile' is a file; expected a folder"),
    (["sweep", "campaign.toml"], "the following arguments are required: -o/--out"),
]  # fmt: skip
ARGPARSE = ("invalid int value", "invalid float value", "invalid choice", "unrecognized argument",
            "arguments are required", "ignored explicit argument")  # fmt: skip


def _run(argv, cwd, importtime=False):
    """The console script with ``argv`` in ``cwd``: (process, wall seconds, the top-level
    modules imported, where ``importtime``)."""
    cmd = [sys.executable, "-X", "importtime", str(SCRIPT)] if importtime else [str(SCRIPT)]
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPROFILEIMPORTTIME"}
    t0 = time.perf_counter()
    proc = subprocess.run([*cmd, *argv], capture_output=True, text=True, cwd=cwd, env=env,
                          timeout=120)  # fmt: skip
    seconds = time.perf_counter() - t0
    modules = None
    if importtime:
        report = [line for line in proc.stderr.splitlines() if line.startswith("import time:")]
        modules = {line.rsplit("|", 1)[-1].strip().split(".")[0] for line in report}
        assert "labquake" in modules, proc.stderr[-2000:]  # the report is there
        proc.stderr = "".join(line + "\n" for line in proc.stderr.splitlines()
                              if not line.startswith("import time:"))  # fmt: skip
    return proc, seconds, modules


def _command(argv):
    return argv[0] if argv and not argv[0].startswith("-") and argv[0] != "nosuchcmd" else None


def _check(argv, status, text, tmp_path):
    where = _folder(tmp_path)
    before = sorted(p.name for p in where.iterdir())
    command = _command(argv)
    proc, _, modules = _run(argv, where, importtime=True)
    # (b) no heavy module was imported by the time the answer came
    heavy = modules & (HEAVY if command in NUMPY_OK else HEAVY | {"numpy"})
    assert not heavy, f"{sorted(heavy)} imported to answer {argv}"
    # (a) the exit status and the message, one line naming the problem
    assert proc.returncode == status, (proc.returncode, proc.stderr)
    assert "Traceback" not in proc.stderr, proc.stderr
    if status == 0:
        assert proc.stdout.startswith(text) and proc.stderr == "", (proc.stdout, proc.stderr)
    else:
        assert proc.stdout == "", proc.stdout
        lines = proc.stderr.splitlines()
        assert lines and text in lines[-1], proc.stderr
        prefix = f"labquake {command}: " if command else "labquake: error: "
        assert lines[-1].startswith(prefix), proc.stderr
        if any(word in text for word in ARGPARSE):  # argparse's: usage, then one line
            assert lines[0].startswith("usage: labquake"), proc.stderr
        else:
            assert len(lines) == 1, proc.stderr
    assert sorted(p.name for p in where.iterdir()) == before, "something was written"
    # (c) and in little time, through the plain console script (the best of three tries
    # where a loaded machine makes one slow)
    times = []
    for _ in range(3):
        plain, seconds, _ = _run(argv, where)
        assert (plain.returncode, plain.stdout, plain.stderr) == (
            proc.returncode, proc.stdout, proc.stderr)  # fmt: skip
        times.append(seconds)
        if seconds < WALL_LIMIT:
            break
    assert min(times) < WALL_LIMIT, f"{argv}: {min(times):.2f} s"


@pytest.mark.parametrize(("argv", "status", "text"), HELP,
                         ids=[" ".join(a) or "(none)" for a, *_ in HELP])  # fmt: skip
def test_help_and_top_level_errors_import_nothing_heavy(argv, status, text, tmp_path):
    _check(argv, status, text, tmp_path)


@pytest.mark.parametrize(("argv", "text"), ERRORS, ids=[" ".join(a) for a, _ in ERRORS])
def test_argument_errors_are_answered_before_the_heavy_imports(argv, text, tmp_path):
    _check(argv, 2, text, tmp_path)


def test_every_command_is_covered():
    from labquake.cli import build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if a.choices and a.dest == "command"]
    commands = set(sub.choices)
    assert set(COMMANDS) == commands
    assert {a[0] for a, _ in ERRORS} == commands


def test_the_import_report_sees_the_heavy_modules_of_a_command_that_runs(tmp_path):
    # the check can fail: a valid export reads the catalogue with pandas
    import numpy as np
    import pandas as pd

    from labquake.data_schema import write_catalog

    rows = pd.DataFrame({"event_id": np.arange(3, dtype=np.int64), "t_hypo": [0.0, 1e-3, 2e-3],
                         "magnitude": [1.0, 2.0, 1.5]})  # fmt: skip
    rows.attrs["units"] = {"event_id": "1", "t_hypo": "s", "magnitude": "1"}
    write_catalog(rows, tmp_path / "events.csv")
    proc, _, modules = _run(["export", "events.csv", "--format", "csv", "-o", "out.csv"],
                            tmp_path, importtime=True)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout == "3 events -> out.csv (csv)\n"
    assert "pandas" in modules and (tmp_path / "out.csv").is_file()


def test_subpackages_import_their_exports_on_first_use(tmp_path):
    # the parser of every command, in a fresh interpreter: the subpackages are imported
    # (their command modules live in them) but none of the modules behind their exports;
    # an export, looked up, imports its module and is the module's own object
    code = (
        "import sys; from labquake.cli import build_parser; build_parser()\n"
        "print(sorted(m for m in sys.modules if m.startswith('labquake.')))\n"
        "import labquake.catalog as c; from labquake.catalog import detect_events\n"
        "import labquake.catalog.detect as d\n"
        "print(detect_events is d.detect_events, 'detect_events' in dir(c),\n"
        "      'detect_events' in c.__all__, 'labquake.catalog.detect' in sys.modules)\n"
        "import labquake.stats as s, labquake.stats.locking as k\n"
        "print(s.stick_slip is k.stick_slip)\n"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=tmp_path, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    first, second, third = proc.stdout.splitlines()
    assert eval(first) == [
        "labquake._lazy", "labquake._paths", "labquake._report_table", "labquake.catalog",
        "labquake.catalog._cli_families", "labquake.cli",
        "labquake.report", "labquake.report_triaxial", "labquake.solver",
        "labquake.solver.tools",
        "labquake.solver.tools.cli", "labquake.stats", "labquake.stats._cli", "labquake.sweep",
    ]  # fmt: skip
    assert second == "True True True True"
    assert third == "True"
