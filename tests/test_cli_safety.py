"""Nothing the user did not ask to replace is overwritten, one writer per folder, and
Ctrl-C says how to go on: ``labquake run`` through the console script."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest

from labquake._folders import LOCK_NAME, folder_lock, refuse_outputs

SCRIPT = str(Path(sys.executable).with_name("labquake"))


def _labquake(*args, cwd):
    return subprocess.run([SCRIPT, *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def _fake_run(path: Path, status: str) -> None:
    with h5py.File(path, "w") as f:
        f.attrs["status"] = status


def test_run_refuses_a_folder_with_an_earlier_run_and_changes_nothing(tmp_path):
    out = tmp_path / "labquake-run"
    out.mkdir()
    _fake_run(out / "run.nc", "complete")
    (out / "events.csv").write_text("precious\n")
    (out / "frequency_magnitude.png").write_bytes(b"old figure")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    t0 = time.monotonic()
    proc = _labquake("run", "-o", str(out), "--t-end", "40e-6", cwd=tmp_path)
    assert proc.returncode == 2
    err = proc.stderr.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("labquake run: error: ")
    assert "holds the outputs of an earlier run" in err[0] and "--overwrite" in err[0]
    assert "status 'complete'" in err[0]
    assert time.monotonic() - t0 < 60  # refused before any simulation
    after = {p.name: p.read_bytes() for p in out.iterdir() if p.name != LOCK_NAME}
    assert after == before


def test_a_stopped_run_is_pointed_to_resume(tmp_path):
    out = tmp_path / "o"
    out.mkdir()
    _fake_run(out / "run.nc", "stopped")
    (out / "run.checkpoint.h5").write_bytes(b"")
    with pytest.raises(FileExistsError, match=r"status 'stopped'.*labquake run -o .* --resume"):
        refuse_outputs(out, ("run.nc", "run.checkpoint.h5"), overwrite=False)
    assert (out / "run.nc").exists() and (out / "run.checkpoint.h5").exists()
    # interrupted by Ctrl-C: the run failed, and its checkpoint still resumes it
    _fake_run(out / "run.nc", "failed: KeyboardInterrupt: ")
    with pytest.raises(FileExistsError, match=r"KeyboardInterrupt.*labquake run -o .* --resume"):
        refuse_outputs(out, ("run.nc", "run.checkpoint.h5"), overwrite=False)
    # complete, its job interrupted before the catalogue: --resume makes it
    _fake_run(out / "run.nc", "complete")
    with pytest.raises(FileExistsError, match=r"--resume` catalogues it"):
        refuse_outputs(out, ("run.nc", "run.checkpoint.h5"), overwrite=False)
    (out / "events.csv").write_text("a catalogue")  # interrupted while drawing: the same
    with pytest.raises(FileExistsError, match=r"--resume` catalogues it"):
        refuse_outputs(out, ("run.nc", "run.checkpoint.h5", "events.csv"), overwrite=False)
    (out / "friction.png").write_bytes(b"")  # a finished job: nothing to go on with
    with pytest.raises(FileExistsError) as finished:
        refuse_outputs(out, ("run.nc", "run.checkpoint.h5", "events.csv"), overwrite=False)
    assert "--resume" not in str(finished.value)
    (out / "events.csv").unlink()
    (out / "friction.png").unlink()
    _fake_run(out / "run.nc", "failed: KeyboardInterrupt: ")
    (out / "run.checkpoint.h5").unlink()
    with pytest.raises(FileExistsError) as no_checkpoint:
        refuse_outputs(out, ("run.nc",), overwrite=False)
    assert "--resume" not in str(no_checkpoint.value)


def test_overwrite_removes_only_the_pipeline_s_own_outputs(tmp_path):
    from labquake.pipeline import OUTPUTS

    (tmp_path / "events.csv").write_text("old")
    (tmp_path / "damage_map.png").write_bytes(b"old")
    (tmp_path / "my_notes.png").write_bytes(b"the user's")  # not ours: kept
    removed = refuse_outputs(tmp_path, OUTPUTS, overwrite=True)
    assert sorted(p.name for p in removed) == ["damage_map.png", "events.csv"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my_notes.png"]


def test_overwrite_removes_only_a_killed_writer_s_temporary_files_of_its_outputs(tmp_path):
    """``--overwrite`` removed every ``*.partial`` in the folder, among them the temporary
    file of another command still writing there (its rename then failed and its output
    was lost).  Only the pipeline's own outputs' temporary files whose writer is dead go."""

    from labquake.pipeline import OUTPUTS

    # (a pid above the kernel's largest: no process has it)
    dead = int(Path("/proc/sys/kernel/pid_max").read_text()) + 1
    live = os.getpid()
    names = {
        f"events.csv.{dead}-0123abcd.partial": False,  # a killed writer's: removed
        f"run.nc.{dead}-89abcdef.partial": False,
        f"events.csv.{live}-00000000.partial": True,  # a live writer's: kept
        f"mine.csv.{dead}-11111111.partial": True,  # another command's: kept
    }
    for name in names:
        (tmp_path / name).write_text("x")
    removed = refuse_outputs(tmp_path, OUTPUTS, overwrite=True)
    assert sorted(p.name for p in removed) == sorted(n for n, kept in names.items() if not kept)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(n for n, k in names.items() if k)
    # a report's folder: the same rule
    from labquake.report import earlier_report

    report = tmp_path / "report"
    report.mkdir()
    for name in ("report.csv", f"report.csv.{dead}-22222222.partial",
                 f"report.md.{live}-33333333.partial", f"mine.csv.{dead}-44444444.partial"):
        (report / name).write_text("x")
    assert sorted(p.name for p in earlier_report(report)) == [
        "report.csv", f"report.csv.{dead}-22222222.partial"]  # fmt: skip
    # a run's figure folder: its figures and a killed writer's of them, not a live one's
    (report / "r0").mkdir()
    for name in ("friction.png", f"friction.png.{dead}-55555555.partial"):
        (report / "r0" / name).write_text("x")
    assert len(earlier_report(report)) == 4
    (report / "r0" / f"damage_map.png.{live}-66666666.partial").write_text("x")
    assert len(earlier_report(report)) == 2  # (a folder with a live writer's file: not ours)


def test_a_second_writer_into_the_same_folder_is_refused(tmp_path):
    out = tmp_path / "busy"
    out.mkdir()
    with folder_lock(out, "labquake run"):
        proc = _labquake("run", "-o", str(out), "--t-end", "40e-6", cwd=tmp_path)
        with pytest.raises(ValueError, match="another labquake run is writing"):
            with folder_lock(out, "labquake run"):
                pass
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines() == [
        f"labquake run: error: another labquake run is writing into {str(out)!r}; wait for "
        "it to end or choose another folder (-o): one writer per folder"
    ]
    assert sorted(p.name for p in out.iterdir()) == []  # (its holder removed the lock file)
    with folder_lock(out):  # released with its holder
        assert (out / LOCK_NAME).is_file()
    assert not (out / LOCK_NAME).exists()


@pytest.mark.skipif(os.name != "posix", reason="flock")
def test_a_lock_taken_on_a_removed_lock_file_is_retaken_on_the_new_one(tmp_path, monkeypatch):
    """The writer before removes the lock file as it lets go.  A second one that opened
    the old file just before, and locks it just after, holds a lock on a removed file;
    were a third to have made and locked a new file meanwhile, both would write.  The
    second sees that its file is no longer the folder's, and takes the new one: refused."""
    import fcntl

    out = tmp_path / "o"
    out.mkdir()
    third = []
    real = fcntl.flock

    def racing_flock(fh, op):
        if not third:  # between the second's open and its flock: the third's turn
            (out / LOCK_NAME).unlink()
            third.append(open(out / LOCK_NAME, "a+"))
            real(third[0], fcntl.LOCK_EX | fcntl.LOCK_NB)
        return real(fh, op)

    monkeypatch.setattr(fcntl, "flock", racing_flock)  # (folder_lock's, imported in it)
    with pytest.raises(ValueError, match="another labquake run is writing"):
        with folder_lock(out, "labquake run"):
            pass
    third[0].close()


@pytest.mark.skipif(os.name != "posix", reason="flock")
def test_a_job_lets_go_without_removing_another_job_s_lock_file(tmp_path):
    """Its lock file removed under it (by hand) and made anew by a second job: the first,
    ending, leaves the second's file, which a third is still refused by."""
    out = tmp_path / "o"
    out.mkdir()
    with folder_lock(out, "labquake run"):
        (out / LOCK_NAME).unlink()
        second = folder_lock(out, "labquake run").__enter__()
    assert (out / LOCK_NAME).is_file()
    with pytest.raises(ValueError, match="another labquake run is writing"):
        with folder_lock(out, "labquake run"):
            pass
    second.__exit__(None, None, None)
    assert not (out / LOCK_NAME).exists()


@pytest.mark.skipif(os.name != "posix", reason="SIGINT to a child process")
def test_ctrl_c_is_one_line_not_a_traceback(tmp_path):
    out = tmp_path / "o"
    # (a child inherits an ignored SIGINT, e.g. from a suite started in the background, and
    # Python then leaves it ignored: the run starts with the default disposition)
    def default_sigint():
        signal.signal(signal.SIGINT, signal.SIG_DFL)

    proc = subprocess.Popen([SCRIPT, "run", "-o", str(out), "--t-end", "60e-6"],
                            stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
                            cwd=tmp_path, preexec_fn=default_sigint)  # fmt: skip
    # interrupt it while it steps (its run file is open): an interrupt that lands inside
    # numba's compiler callbacks is swallowed by ctypes, so wait for the stepping, and
    # press again if the first did not take
    deadline = time.monotonic() + 300
    while not list(out.glob("run.nc*")) and time.monotonic() < deadline and proc.poll() is None:
        time.sleep(0.2)
    # (a cold numba cache compiles kernels lazily while it steps, for minutes on a loaded
    # machine: press until it stops, within the deadline)
    deadline = time.monotonic() + 420
    while proc.poll() is None and time.monotonic() < deadline:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            continue
    if proc.poll() is None:
        proc.kill()
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    last = err.strip().splitlines()[-1]
    assert last.startswith("labquake run: interrupted"), err
    assert "File " not in last


def test_an_output_that_appears_while_a_command_writes_is_not_replaced(tmp_path):
    """A command without --overwrite checks its output path when it starts and writes at
    the end; a file another writer put there meanwhile was replaced.  The exclusive
    finish keeps that file and the new one beside it, and says where."""
    from labquake._paths import replacing
    from labquake.data_schema import read_catalog, write_catalog

    path = tmp_path / "cat.csv"
    kept_as = r"appeared while .* kept as .*cat\.\d+-[0-9a-f]{4}\.csv"
    with pytest.raises(FileExistsError, match=kept_as):
        with replacing(path, exclusive=True) as tmp:
            tmp.write_text("this command's")
            path.write_text("the other writer's")  # (it got there first)
    assert path.read_text() == "the other writer's"
    (kept,) = [p for p in tmp_path.iterdir() if p != path]
    assert kept.read_text() == "this command's"
    with replacing(tmp_path / "new.csv", exclusive=True) as tmp:  # a free path: written
        tmp.write_text("x")
    assert (tmp_path / "new.csv").read_text() == "x" and len(list(tmp_path.iterdir())) == 3
    from .test_catalogue_safety import _events

    events = read_catalog(write_catalog(_events(4), tmp_path / "a.csv"))
    with pytest.raises(FileExistsError, match="overwrite=True"):
        write_catalog(events, tmp_path / "a.csv", overwrite=False)
    write_catalog(events, tmp_path / "a.csv")  # (the default replaces, as before)


@pytest.mark.parametrize(("argv", "said"), [
    (["run", "--t-end", "-1e-6"], "scene key 't_end' is -1e-06; expected > 0"),
    (["run", "--threshold", "-2.5E+1"], "threshold is -25.0 m/s; expected a positive"),
    (["simulate", "demo", "--stop-at", "-2e-6"], "--stop-at is -2e-06; expected a simulated"),
])  # fmt: skip
def test_a_negative_number_in_exponent_notation_is_a_value_not_an_option(tmp_path, capsys,
                                                                         argv, said):  # fmt: skip
    """argparse knew -1 and -0.5 but read -1e-6 as an option ("expected one argument"):
    the value now reaches its own check, which names it."""
    from labquake.cli import main

    assert main([*argv, "-o", str(tmp_path / "out.nc")]) == 2
    err = capsys.readouterr().err
    assert said in err and "expected one argument" not in err
    assert not (tmp_path / "out.nc").exists()
