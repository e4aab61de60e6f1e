"""A new user's first hour: one spelling of the output option, scene values refused
before any work, a projected wall time before the first step, Ctrl-C while numba
compiles, and one writer per run file (through the console script, as in
tests/test_cli_safety.py, or through ``labquake.cli.main``)."""

import argparse
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from labquake._paths import run_file_lock
from labquake.cli import build_parser, main
from labquake.solver.scenes import load_scene

SCRIPT = str(Path(sys.executable).with_name("labquake"))
# a fault run of a few thousand steps (about a second on one thread): coarse grains on a
# flat cut; one numba thread, as a machine shared with other jobs runs fastest
TINY = ["demo", "--set", "grain_size=100e-6", "--set", "fault_surface=flat",
        "--set", "isotropic_duration=2e-6"]  # fmt: skip
ONE_THREAD = {"NUMBA_NUM_THREADS": "1"}


def _default_sigint():
    # (a child inherits an ignored SIGINT from a suite started in the background)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _labquake(*args, cwd, env=None, timeout=300):
    environ = {k: v for k, v in os.environ.items() if k != "LABQUAKE_LOG_INTERVAL"}
    environ.update(env or {})
    return subprocess.run([SCRIPT, *args], capture_output=True, text=True, cwd=cwd,
                          env=environ, timeout=timeout)  # fmt: skip


def _one_error_line(err: str, prefix: str) -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(prefix), err
    return lines[0]


# -- 1. the output option: -o/--out everywhere, the old long spellings still accepted ------
# (command, the arguments it needs besides -o, the attribute the command reads, old spelling)
OUTPUT_OPTIONS = [
    ("run", [], "out", "--out"),
    ("report", ["run.nc"], "out", "--out"),
    ("sweep", ["campaign.toml"], "out", "--out"),
    ("detect", ["run.nc"], "output", "--output"),
    ("cluster", ["events.csv"], "output", "--output"),
    ("export", ["events.csv", "--format", "csv"], "output", "--output"),
    ("simulate", ["demo"], "output", "--output"),
    ("plot", ["run.nc"], "outdir", "--outdir"),
]


@pytest.mark.parametrize("command, needed, dest, old", OUTPUT_OPTIONS)
def test_every_command_takes_o_out_and_its_old_spelling(command, needed, dest, old):
    parser = build_parser(command)
    for spelling in ("-o", "--out", old):
        args = parser.parse_args([command, *needed, spelling, "target"])
        assert getattr(args, dest) == "target", spelling
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    text = sub.choices[command].format_help()
    assert " --out " in text  # the documented spelling; the old one is not shown
    assert "--output" not in text and "--outdir" not in text


def test_the_old_spelling_reaches_the_command_s_own_checks(tmp_path):
    (tmp_path / "run.nc").write_text("not read\n")
    (tmp_path / "afile").write_text("")
    for spelling in ("-o", "--out", "--outdir"):
        proc = _labquake("plot", "run.nc", spelling, "afile", cwd=tmp_path)
        assert proc.returncode == 2
        line = _one_error_line(proc.stderr, "labquake plot: error: ")
        assert "-o/--out 'afile' is a file; expected a folder" in line


# -- 2. scene values refused at validation, on every path ---------------------------------
@pytest.mark.parametrize("scene, t_end, iso", [("demo", 5e-6, 3e-05), ("shear", 20e-6, 3e-05),
                                               ("triaxial-small", 30e-6, 6e-05)])  # fmt: skip
def test_t_end_inside_the_isotropic_stage_is_refused(scene, t_end, iso):
    with pytest.raises(ValueError) as info:
        load_scene(scene, t_end=t_end)
    message = str(info.value)
    assert f"'t_end' is {t_end!r} s" in message and f"'isotropic_duration' is {iso!r} s" in message
    load_scene(scene, t_end=t_end, isotropic_duration=0.5 * t_end)  # loading after it: fine


@pytest.mark.parametrize("scene", ["demo", "shear"])
@pytest.mark.parametrize("nu", [0.5, 0.7, -1.0, -3.0])
def test_poisson_ratios_outside_minus_one_to_one_half_are_refused(scene, nu):
    with pytest.raises(ValueError, match=rf"'poisson_ratio' is {nu!r}; expected -1 < "):
        load_scene(scene, poisson_ratio=nu)
    load_scene(scene, poisson_ratio=0.49)


def test_block_poisson_ratio_is_refused_where_the_build_would_refuse_it():
    for nu in (0.5, -0.1):
        with pytest.raises(ValueError, match=r"'block_poisson_ratio' is .*; expected 0 <= "):
            load_scene("demo", block_poisson_ratio=nu)
    load_scene("demo", block_poisson_ratio=0.3)


@pytest.mark.parametrize("scene", ["demo", "shear", "triaxial-small"])
def test_a_negative_seed_is_refused(scene):
    with pytest.raises(ValueError, match=r"scene key 'seed' is -1; expected >= 0"):
        load_scene(scene, seed=-1)


def _listing(folder: Path) -> list:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


@pytest.mark.parametrize("setting, message", [
    ("t_end=5e-6", "scene key 't_end' is 5e-06 s, not after the isotropic stage "
                   "('isotropic_duration' is 3e-05 s)"),
    ("poisson_ratio=0.5", "scene key 'poisson_ratio' is 0.5; expected -1 < poisson_ratio < 0.5"),
    ("seed=-2", "scene key 'seed' is -2; expected >= 0"),
    # (the grain-size rescaling of k and the gaps divided by it first: a ZeroDivisionError)
    ("grain_size=0", "scene key 'grain_size' is 0.0; expected > 0"),
])  # fmt: skip
def test_simulate_refuses_bad_scene_values_in_one_line(tmp_path, capsys, setting, message):
    before = _listing(tmp_path)
    assert main(["simulate", "demo", "-o", str(tmp_path / "x.nc"), "--set", setting]) == 2
    _one_error_line(capsys.readouterr().err, f"labquake simulate: {message}")
    assert _listing(tmp_path) == before


def test_run_and_sweep_refuse_t_end_inside_the_isotropic_stage(tmp_path, capsys):
    out = tmp_path / "labquake-run"
    assert main(["run", "--t-end", "5e-6", "-o", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err, "labquake run: error: scene key 't_end' is")
    assert "'isotropic_duration' is 3e-05 s" in line
    assert not out.exists()
    campaign = tmp_path / "c.toml"
    campaign.write_text('scene = "demo"\n[grid]\nt_end = [50e-6, 4e-6]\n')
    assert main(["sweep", str(campaign), "-o", str(tmp_path / "sweep")]) == 2
    line = _one_error_line(capsys.readouterr().err, "labquake sweep: error: ")
    assert "'t_end' is 4e-06 s" in line and "'isotropic_duration' is 3e-05 s" in line
    assert not (tmp_path / "sweep").exists()


@pytest.mark.parametrize("value", ["0", "-0.5", "nan", "inf"])
def test_stop_at_must_be_a_positive_finite_time(tmp_path, value):
    run = tmp_path / "r.nc"
    run.write_bytes(b"")
    for argv in (["simulate", "demo", "-o", "x.nc", "--stop-at", value],
                 ["simulate", "--resume", "r.nc", "--stop-at", value]):  # fmt: skip
        proc = _labquake(*argv, cwd=tmp_path)
        assert proc.returncode == 2
        line = _one_error_line(proc.stderr, "labquake simulate: --stop-at is ")
        assert line.endswith("; expected a simulated time > 0 [s]")
    assert _listing(tmp_path) == ["r.nc"]
    from labquake.solver import resume, simulate

    with pytest.raises(ValueError, match=r"stop_at is .*; expected a simulated time > 0"):
        simulate(load_scene("demo"), tmp_path / "y.nc", stop_at=float(value))
    with pytest.raises(ValueError, match=r"stop_at is .*; expected a simulated time > 0"):
        resume(run, stop_at=float(value))
    assert _listing(tmp_path) == ["r.nc"]


def test_a_stop_at_or_after_the_end_is_refused_not_ignored(tmp_path):
    """--stop-at past t_end would never stop the run: said before anything is written."""
    proc = _labquake("simulate", *TINY, "--set", "t_end=3e-6", "--stop-at", "5e-5", "-o",
                     "x.nc", cwd=tmp_path)  # fmt: skip
    assert proc.returncode == 2
    line = _one_error_line(proc.stderr, "labquake simulate: stop_at is 5e-05 s, at or after ")
    assert "the scene's t_end = 3e-06 s" in line
    assert _listing(tmp_path) == []


# -- 3. the steps and projected wall time before the first step ---------------------------
def test_a_run_starts_with_its_steps_and_projected_wall_time(tmp_path):
    out = tmp_path / "p.nc"
    proc = _labquake("simulate", *TINY, "--set", "t_end=2.4e-6", "-o", str(out), cwd=tmp_path,
                     env=ONE_THREAD)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    # the first line (after numba's, on a cold cache), before any progress line
    first = next(line for line in proc.stderr.splitlines() if "numba is compiling" not in line)
    # 2.4 us at the demo's 0.9 ns step: 2 667 steps; about 140 grains of 100 um
    assert first.startswith("demo: 2,667 steps of 9e-10 s (t_end = 2.4e-06 s), "), first
    assert " grains: about " in first and "of wall time (at 1.6 us per grain and step" in first
    assert "docs/performance.md" in first and "more than 1 h" not in first
    assert not (tmp_path / "p.nc.lock").exists()  # the run file's lock goes with its writer
    quiet = _labquake("simulate", *TINY, "--set", "t_end=2.4e-6", "-o", str(tmp_path / "q.nc"),
                      "-q", cwd=tmp_path, env=ONE_THREAD)  # fmt: skip
    assert quiet.returncode == 0 and quiet.stderr == "", quiet.stderr


def test_a_projection_over_an_hour_is_said_plainly(tmp_path):
    # t_end = 1 s by mistake: said in the first line; --stop-at ends this one at once
    proc = _labquake("simulate", *TINY, "--set", "t_end=1.0", "--stop-at", "2.05e-6", "-o",
                     str(tmp_path / "long.nc"), cwd=tmp_path, env=ONE_THREAD)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    first = next(line for line in proc.stderr.splitlines() if " steps of " in line)
    assert first.startswith("demo: 1,111,111,111 steps of 9e-10 s (t_end = 1 s)"), first
    assert " days of wall time " in first
    assert first.endswith("; that is more than 1 h: if t_end = 1 s is not what you meant, "
                          "stop it (Ctrl-C) and change it")  # fmt: skip


def test_a_sweep_projects_its_campaign():
    from labquake.sweep import _projection_line, load_campaign, resolve_scenes

    campaign = load_campaign('scene = "demo"\n[grid]\nseed = [0, 1, 2]\n', text=True)
    scenes = resolve_scenes(campaign)
    line = _projection_line(scenes, campaign.runs, len(campaign.runs), workers=2)
    # three demos of 161 111 steps, about 580 grains: 3 x 2.4 min on two workers
    assert line.startswith("labquake sweep: 3 of 3 runs to do, 483,333 steps in all "), line
    assert "about 577 grains each): about 3.6 min of wall time on 2 workers (at 1.6 us" in line
    long = load_campaign('scene = "demo"\n[overrides]\nt_end = 1.0\n', text=True)
    line = _projection_line(resolve_scenes(long), long.runs, 1, workers=1)
    assert "more than 1 h: if the campaign's t_end is not what you meant" in line


def test_a_kernel_numba_compiles_is_said_once_and_not_with_quiet(capsys, caplog):
    import numba

    from labquake.solver.drivers._progress import compilation_notice

    @numba.njit
    def plus_one(x):
        return x + 1

    with compilation_notice("demo", enabled=False):
        plus_one(1)  # compiled for ints: nothing said
    with compilation_notice("demo"):
        plus_one(1)  # compiled already: nothing said either
        plus_one(1.5)  # compiled for floats
        plus_one(1j)  # and for complex numbers: still one line
    # (on stderr, or through the logger where logging shows INFO)
    said = capsys.readouterr().err.strip().splitlines() + caplog.messages
    assert len(said) == 1 and said[0].startswith("demo: numba is compiling the solver's kernels")


# -- 4. Ctrl-C, also while numba compiles -------------------------------------------------
def test_an_interrupt_inside_llvmlite_is_held_until_it_hands_back(tmp_path):
    """Raised inside llvmlite's ctypes callbacks, a KeyboardInterrupt is dropped: the
    handler holds it there and raises it as soon as that code has returned."""
    from labquake._interrupt import interrupts

    where = tmp_path / "llvmlite" / "binding" / "fake.py"  # (llvmlite's code, by its path)
    code = compile("def callback(work):\n    work()\n    return 'done'\n", str(where), "exec")
    fake = {}
    exec(code, fake)

    def work():  # an interrupt arrives while LLVM calls back into Python
        signal.raise_signal(signal.SIGINT)
        time.sleep(0.3)  # (the handler tries again every 0.05 s meanwhile)

    # (Python's own handler, also where the suite was started with SIGINT ignored)
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            with interrupts("simulate", lambda: "unused"):
                assert fake["callback"](work) == "done"  # not interrupted inside it
                time.sleep(5)  # ... but right after it
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
        with pytest.raises(KeyboardInterrupt):  # outside llvmlite: at once
            with interrupts("simulate", lambda: "unused"):
                signal.raise_signal(signal.SIGINT)
                time.sleep(5)
        with pytest.raises(KeyboardInterrupt):  # the command ends while one is held: then
            with interrupts("simulate", lambda: "unused"):
                fake["callback"](lambda: signal.raise_signal(signal.SIGINT))
    finally:
        signal.signal(signal.SIGINT, inherited)


SECOND_PRESS = """
import signal, sys, time
from labquake._interrupt import interrupts
signal.signal(signal.SIGINT, signal.default_int_handler)
fake = {}
exec(compile("def callback(work):\\n    work()\\n", sys.argv[1], "exec"), fake)
def work():
    signal.raise_signal(signal.SIGINT)  # held: inside llvmlite
    signal.raise_signal(signal.SIGINT)  # pressed again: the process ends at once
    time.sleep(60)
with interrupts("simulate", lambda: "labquake simulate: interrupted; how to go on"):
    fake["callback"](work)
"""


def test_a_second_ctrl_c_while_one_is_held_ends_the_process_at_once(tmp_path):
    where = tmp_path / "llvmlite" / "fake.py"
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", SECOND_PRESS, str(where)], capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert proc.returncode == 130 and time.monotonic() - t0 < 30, proc.stderr
    assert proc.stderr == "labquake simulate: interrupted; how to go on\n"


def _fake_run(path: Path, status: str) -> None:
    import h5py

    with h5py.File(path, "w") as f:
        f.attrs["status"] = status


def test_the_interrupted_line_says_how_to_go_on(tmp_path):
    from labquake.cli import _resume_hint

    parser = build_parser("simulate")
    run = tmp_path / "r.nc"
    args = parser.parse_args(["simulate", "demo", "-o", str(run)])
    assert _resume_hint(args).startswith("; nothing resumable was written")
    _fake_run(run, "failed: KeyboardInterrupt: ")
    assert _resume_hint(args).startswith("; nothing resumable was written")  # no checkpoint
    (tmp_path / "r.checkpoint.h5").write_bytes(b"")
    assert _resume_hint(args) == f"; `labquake simulate --resume {run}` continues it"
    resumed = parser.parse_args(["simulate", "--resume", str(run)])
    assert _resume_hint(resumed) == f"; `labquake simulate --resume {run}` continues it"
    _fake_run(run, "complete")
    assert _resume_hint(args) == f"; the run file {str(run)!r} is complete"
    folder = tmp_path / "o"
    folder.mkdir()
    assert _resume_hint(build_parser("run").parse_args(["run", "-o", str(folder)])) == (
        f"; nothing resumable was written (no checkpoint beside {str(folder / 'run.nc')!r})"
    )
    _fake_run(folder / "run.nc", "failed: KeyboardInterrupt: ")
    (folder / "run.checkpoint.h5").write_bytes(b"")
    assert _resume_hint(build_parser("run").parse_args(["run", "-o", str(folder)])) == (
        f"; `labquake run -o {folder} --resume` continues it"
    )
    _fake_run(folder / "run.nc", "complete")  # interrupted while cataloguing
    assert _resume_hint(build_parser("run").parse_args(["run", "-o", str(folder)])) == (
        f"; the run file {str(folder / 'run.nc')!r} is complete: `labquake run -o {folder} "
        "--resume` catalogues it"
    )


@pytest.mark.skipif(os.name != "posix", reason="SIGINT to a child process")
def test_ctrl_c_while_numba_compiles_ends_the_run_in_one_line(tmp_path):
    """On an empty numba cache (its own folder): Ctrl-C while the kernels compile ends the
    run with exit status 130 and one line, not a traceback of numba's."""
    env = {k: v for k, v in os.environ.items() if k != "LABQUAKE_LOG_INTERVAL"}
    env.update(ONE_THREAD, NUMBA_CACHE_DIR=str(tmp_path / "numba-cache"))
    run = tmp_path / "c.nc"
    proc = subprocess.Popen([SCRIPT, "simulate", *TINY, "--set", "t_end=3e-6", "-o", str(run)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path, env=env, preexec_fn=_default_sigint)  # fmt: skip
    lines, compiling = [], threading.Event()

    def read():
        for line in proc.stderr:
            lines.append(line.rstrip("\n"))
            if "numba is compiling" in line:
                compiling.set()

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    try:
        assert compiling.wait(120), lines
        time.sleep(1.5)  # into the compilation
        assert proc.poll() is None, lines
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait()
        reader.join(10)
    text = "\n".join(lines)
    assert proc.returncode == 130, text
    assert "Traceback" not in text and "Exception ignored" not in text, text
    assert lines[-1] == (f"labquake simulate: interrupted; nothing resumable was written (no "
                         f"checkpoint beside {str(run)!r})"), text  # fmt: skip


# -- 5. one writer per run file ------------------------------------------------------------
HOLDER = """
import sys, time
from labquake._paths import run_file_lock
with run_file_lock(sys.argv[1]):
    print("locked", flush=True)
    time.sleep(120)
"""


def test_a_second_writer_of_a_run_file_is_refused_naming_the_holder(tmp_path):
    run = tmp_path / "r.nc"
    _fake_run(run, "stopped")
    before = run.read_bytes()
    holder = subprocess.Popen([sys.executable, "-c", HOLDER, str(run)], stdout=subprocess.PIPE,
                              text=True)  # fmt: skip
    try:
        assert holder.stdout.readline().strip() == "locked"
        expected = (f"labquake simulate: {str(run)!r} is being written by another process "
                    f"(pid {holder.pid}, lock {str(run) + '.lock'!r}); wait for it to end or "
                    "write another file: one writer per run file")  # fmt: skip
        for argv in (["simulate", "demo", "-o", str(run)], ["simulate", "--resume", str(run)]):
            proc = _labquake(*argv, cwd=tmp_path)
            assert proc.returncode == 2
            assert proc.stderr.strip() == expected
        # the library's own lock (taken by simulate and resume, whoever calls them)
        from labquake.solver import resume, simulate

        for call in (lambda: simulate(load_scene("demo"), run),
                     lambda: resume(run)):  # fmt: skip
            with pytest.raises(ValueError, match=rf"\(pid {holder.pid}, lock "):
                call()
        assert run.read_bytes() == before
    finally:
        holder.kill()
        holder.wait()
    assert run.read_bytes() == before


def test_a_lock_a_killed_writer_left_is_taken_over_with_a_warning(tmp_path, caplog):
    run = tmp_path / "r.nc"
    lock = tmp_path / "r.nc.lock"
    lock.write_text("999999999\n")  # no such process holds it
    with caplog.at_level(logging.WARNING, logger="labquake"):
        with run_file_lock(run):
            assert lock.read_text() == f"{os.getpid()}\n"
    assert "taking over the lock" in caplog.text and "pid 999999999" in caplog.text
    assert not lock.exists()


def test_two_writers_of_one_run_file_through_the_console_script(tmp_path):
    """A real writer holds its run file: a second one is refused (through a link to the
    file too); killed, it leaves its lock file, which the resumed run takes over."""
    run = tmp_path / "w.nc"
    env = {k: v for k, v in os.environ.items() if k != "LABQUAKE_LOG_INTERVAL"}
    env.update(ONE_THREAD)
    writer = subprocess.Popen([SCRIPT, "simulate", *TINY, "--set", "t_end=200e-6", "--set",
                               "snapshot_interval=1e-6", "-o", str(run), "-q"], cwd=tmp_path,
                              env=env, stdout=subprocess.DEVNULL,
                              stderr=subprocess.PIPE)  # fmt: skip
    checkpoint = tmp_path / "w.checkpoint.h5"
    try:
        deadline = time.monotonic() + 120
        while not checkpoint.exists() and writer.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert writer.poll() is None and checkpoint.exists()
        second = _labquake("simulate", *TINY, "--set", "t_end=3e-6", "-o", str(run),
                           cwd=tmp_path)  # fmt: skip
        assert second.returncode == 2
        assert f"is being written by another process (pid {writer.pid}, " in second.stderr
        again = _labquake("simulate", "--resume", str(run), cwd=tmp_path)
        assert again.returncode == 2 and f"(pid {writer.pid}, " in again.stderr
        alias = tmp_path / "alias.nc"  # the same file under another name: the same lock
        alias.symlink_to(run)
        linked = _labquake("simulate", "--resume", str(alias), cwd=tmp_path)
        assert linked.returncode == 2 and f"(pid {writer.pid}, " in linked.stderr
    finally:
        writer.kill()
        writer.wait()
    assert (tmp_path / "w.nc.lock").read_text() == f"{writer.pid}\n"  # left behind
    resumed = _labquake("simulate", "--resume", str(run), "--stop-at", "2.1e-6", "-q",
                        cwd=tmp_path, env=ONE_THREAD)  # fmt: skip
    assert resumed.returncode == 0, resumed.stderr
    assert f"taking over the lock {str(run) + '.lock'!r} that pid {writer.pid} left" in (
        resumed.stderr
    )
    assert not (tmp_path / "w.nc.lock").exists()


@pytest.mark.parametrize("kind", ["resumable", "no checkpoint", "not a run file"])
def test_simulate_replaces_nothing_it_was_not_asked_to(tmp_path, kind):
    """A stopped run its checkpoint can continue, a run file without one, and a file that
    is not a run file (a catalogue given as -o by mistake) are all refused before any
    work, saying what they are; nothing is touched."""
    import h5py

    from labquake.solver import load_scene, simulate

    path = tmp_path / ("precious.csv" if kind == "not a run file" else "run.nc")
    if kind == "not a run file":
        path.write_text("event_id,t_hypo\n0,1e-6\n")
    else:
        with h5py.File(path, "w") as f:
            f.attrs["status"] = "stopped"
        if kind == "resumable":
            (tmp_path / "run.checkpoint.h5").write_bytes(b"checkpoint")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    expected = {"resumable": r"resumable run \(status 'stopped'\): 'labquake simulate --resume",
                "no checkpoint": r"run file \(status 'stopped', no checkpoint\)",
                "not a run file": "exists and is not a run file"}[kind]  # fmt: skip
    with pytest.raises(FileExistsError, match=expected) as exc:
        simulate(load_scene("demo"), path, progress=False)
    assert "--overwrite" in str(exc.value)
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_a_python_started_in_the_checkout_finds_the_four_parts(tmp_path):
    """README's first command installs with ``pip install .`` in the checkout; a Python
    started there then imports the checkout's ``labquake/`` folder, before the installed
    package, and the parts that pyproject.toml maps into it at install (``solver/``,
    ``catalog/``, ``stats/``, ``data_schema/``, its siblings) were not found.  A checkout
    of the same layout, with stand-in parts, in an interpreter without site-packages (no
    install to fall back on): the four parts are found, and nothing else of the checkout
    becomes part of the package."""
    import shutil

    import labquake

    root = tmp_path / "checkout"
    (root / "labquake").mkdir(parents=True)
    shutil.copy(labquake.__file__, root / "labquake" / "__init__.py")
    (root / "pyproject.toml").write_text("[project]\nname = 'labquake'\n")
    for part in ("catalog", "data_schema", "solver", "stats", "tests"):
        (root / part).mkdir()
        (root / part / "__init__.py").write_text(f"PART = {part!r}\n")
    (root / "solver" / "contact.py").write_text("ROOM = 'contact'\n")
    code = ("import importlib, labquake.data_schema, labquake.stats, labquake.solver.contact\n"
            "print(labquake.data_schema.PART, labquake.stats.PART, labquake.solver.contact.ROOM)\n"
            "for name in ('labquake.tests', 'labquake.labquake'):\n"
            "    try:\n"
            "        importlib.import_module(name)\n"
            "        print('imported', name)\n"
            "    except ModuleNotFoundError:\n"
            "        pass\n")  # fmt: skip
    done = subprocess.run([sys.executable, "-S", "-c", code], cwd=root, capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == ["data_schema", "stats", "contact"]
    # an installed package (its parts inside it), a pyproject.toml beside it or not, adds
    # no finder: its own parts are the ones imported
    site = tmp_path / "site"
    installed = site / "labquake"
    installed.mkdir(parents=True)
    shutil.copy(labquake.__file__, installed / "__init__.py")
    (site / "pyproject.toml").write_text("[project]\nname = 'other'\n")
    for part in ("catalog", "data_schema", "solver", "stats"):
        for where in (installed, site):
            (where / part).mkdir()
            (where / part / "__init__.py").write_text(f"PART = {str(where)!r}\n")
    code = ("import sys, labquake, labquake.stats\n"
            "print(labquake.stats.PART, any(type(f).__name__ == '_CheckoutParts' "
            "for f in sys.meta_path))")  # fmt: skip
    done = subprocess.run([sys.executable, "-S", "-c", code], cwd=site, capture_output=True,
                          text=True, timeout=60)  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert done.stdout.split() == [str(installed), "False"]
