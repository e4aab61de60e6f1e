"""``labquake simulate`` (triaxial and sawcut scenes) says how it is going when stderr is no
terminal."""

import importlib
import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest

from labquake.cli import main
from labquake.solver.drivers.triaxial import TriaxialRunner

# the module, not the function of the same name that labquake.solver exports
simulate_module = importlib.import_module("labquake.solver.drivers.simulate")

SHORT = ["--set", "isotropic_duration=1e-6", "--set", "t_end=3e-6",
         "--set", "history_interval=0.2e-6"]  # fmt: skip


@pytest.fixture
def plain_process(monkeypatch):
    """A ``labquake simulate`` in a batch job: nothing set up to show INFO records."""
    monkeypatch.setattr(logging.getLogger("labquake.solver"), "level", logging.NOTSET)
    monkeypatch.setattr(logging.getLogger(), "level", logging.WARNING)


def _progress_lines(err):
    return [line for line in err.splitlines() if "steps/s" in line]


def test_triaxial_run_prints_progress_lines_off_a_terminal(tmp_path, capsys, monkeypatch,
                                                           plain_process):  # fmt: skip
    monkeypatch.setattr(TriaxialRunner, "LOG_INTERVAL", 0.0)
    out = tmp_path / "tri.nc"
    assert main(["simulate", "triaxial-small", "-o", str(out), *SHORT]) == 0
    err = capsys.readouterr().err
    lines = _progress_lines(err)
    assert len(lines) >= 10, err
    first, last = lines[0], lines[-1]
    assert first.startswith("triaxial-small: t = ") and "(isotropic)" in first
    assert "of 3e-06 s (loading)" in last and "left" in last
    assert "triaxial-small: 500 steps in " in err.splitlines()[-1]  # 3 us at 6 ns
    # simulated time grows line by line
    times = [float(line.split("t = ")[1].split(" ")[0]) for line in lines]
    assert times == sorted(times) and times[-1] == pytest.approx(3e-6)


def test_progress_lines_are_rate_limited_and_quiet_means_quiet(tmp_path, capsys, plain_process):
    # the default interval (30 s of wall time) is longer than this run: the closing line only
    assert main(["simulate", "triaxial-small", "-o", str(tmp_path / "a.nc"), *SHORT]) == 0
    err = capsys.readouterr().err
    assert not _progress_lines(err) and "500 steps in" in err
    assert main(["simulate", "triaxial-small", "-o", str(tmp_path / "b.nc"), "-q", *SHORT]) == 0
    assert "steps" not in capsys.readouterr().err


def test_configured_logging_gets_the_lines_once(tmp_path, capsys, caplog, monkeypatch):
    # logging set up by the caller: the lines go there, nothing extra is written to stderr
    monkeypatch.setattr(TriaxialRunner, "LOG_INTERVAL", 0.0)
    with caplog.at_level(logging.INFO, logger="labquake.solver"):
        simulate_module.simulate(
            simulate_module.load_scene("triaxial-small", isotropic_duration=1e-6, t_end=2e-6),
            tmp_path / "c.nc",
        )
    assert len([r for r in caplog.records if "steps/s" in r.getMessage()]) >= 5
    assert not _progress_lines(capsys.readouterr().err)


# a sawcut (fault) run of a few microseconds: the demo scene, coarse grains, a flat fault
# a history row (and a chance of a progress line) every 40 steps: the lines come between
# the time loop's calls, once per history interval
TINY_SAWCUT = ["demo", "--set", "grain_size=100e-6", "--set", "t_end=3e-6",
               "--set", "isotropic_duration=2e-6", "--set", "fault_surface=flat",
               "--set", "output_interval=2e-8", "--set", "history_interval=8e-8"]  # fmt: skip


def _console(args, env_extra, cwd):
    """``labquake ...`` through the installed console script, stderr a pipe (no terminal)."""
    script = Path(sys.executable).with_name("labquake")
    env = {k: v for k, v in os.environ.items() if k != "LABQUAKE_LOG_INTERVAL"}
    env.update(env_extra)
    return subprocess.run([str(script), *args], capture_output=True, text=True, env=env,
                          cwd=cwd, timeout=600)  # fmt: skip


def test_sawcut_run_prints_progress_lines_off_a_terminal(tmp_path):
    out = tmp_path / "missing" / "folder" / "X.nc"  # made before the run, not after it
    proc = _console(["simulate", *TINY_SAWCUT, "-o", str(out)],
                    {"LABQUAKE_LOG_INTERVAL": "0"}, tmp_path)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.strip() == str(out) and out.is_file()
    lines = _progress_lines(proc.stderr)
    assert len(lines) >= 10, proc.stderr
    assert all(line.startswith("demo: t = ") and " of 3e-06 s (" in line and " events, about "
               in line and line.endswith(" s left") for line in lines), lines  # fmt: skip
    assert "(isotropic), " in lines[0] and "(loading), " in lines[-1]
    # simulated time and step count grow line by line, up to the end; a closing line
    times = [float(line.split("t = ")[1].split(" ")[0]) for line in lines]
    steps = [int(line.split("), ")[1].split(" steps")[0]) for line in lines]
    # (up to the last whole step: 1.55 ns ones do not land on 3 us exactly)
    assert times == sorted(times) and times[0] > 0 and times[-1] == pytest.approx(3e-6, abs=2e-9)
    assert steps == sorted(steps) and steps[0] > 0
    closing = proc.stderr.splitlines()[-1]
    assert closing.startswith(f"demo: {steps[-1]} steps in ") and closing.endswith(" s")
    assert "Traceback" not in proc.stderr


def test_sawcut_progress_default_interval_and_quiet(tmp_path, capsys, monkeypatch,
                                                   plain_process):  # fmt: skip
    # the default 30 s is longer than this run: the closing line only; -q: nothing at all
    monkeypatch.delenv("LABQUAKE_LOG_INTERVAL", raising=False)
    assert main(["simulate", *TINY_SAWCUT, "-o", str(tmp_path / "a.nc")]) == 0
    err = capsys.readouterr().err
    assert not _progress_lines(err) and err.startswith("demo: ") and " steps in " in err, err
    monkeypatch.setenv("LABQUAKE_LOG_INTERVAL", "0")
    assert main(["simulate", *TINY_SAWCUT, "-o", str(tmp_path / "b.nc"), "-q"]) == 0
    assert "steps" not in capsys.readouterr().err
    # the module attribute (what FaultRunner reads where the variable is not set) still works
    from labquake.solver.drivers.fault import FaultRunner

    monkeypatch.delenv("LABQUAKE_LOG_INTERVAL")
    monkeypatch.setattr(FaultRunner, "LOG_INTERVAL", 0.0)
    assert main(["simulate", *TINY_SAWCUT, "-o", str(tmp_path / "c.nc")]) == 0
    assert len(_progress_lines(capsys.readouterr().err)) >= 10


@pytest.mark.parametrize("value", ["-1", "soon", "inf"])
def test_bad_log_interval_is_refused_before_any_work(tmp_path, value):
    out = tmp_path / "new" / "X.nc"
    proc = _console(["simulate", *TINY_SAWCUT, "-o", str(out)],
                    {"LABQUAKE_LOG_INTERVAL": value}, tmp_path)  # fmt: skip
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"labquake simulate: LABQUAKE_LOG_INTERVAL={value!r}: expected a number of seconds "
        ">= 0 (wall time between progress lines off a terminal)"
    )
    assert not (tmp_path / "new").exists()  # refused before the output folder was made


def test_the_terminal_bar_says_the_time_left_from_the_rate_after_compilation(
        tmp_path, monkeypatch):  # fmt: skip
    """On a terminal, tqdm's own time left (its rate from the start, numba's compilation
    included) projected a 2.5-minute demo to hours; the bar shows the runner's, measured
    after the first chunk, and none before it."""
    import io

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    screen = Terminal()
    monkeypatch.setattr(sys, "stderr", screen)
    assert main(["simulate", "triaxial-small", "-o", str(tmp_path / "t.nc"), *SHORT]) == 0
    frames = [f for f in screen.getvalue().replace("\r", "\n").splitlines() if "t=" in f]
    assert frames and "<" not in frames[-1].split("|")[-1]  # (no tqdm remaining)
    assert "left" in frames[-1] and "left" not in frames[0]
    assert frames[-1].rstrip().endswith((" s left", " min left", " h left"))
