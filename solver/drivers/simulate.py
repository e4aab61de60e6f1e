"""``simulate(scene, out_path)``: run a scene and write its run file."""

from __future__ import annotations

import contextlib
import logging
import math
import sys
from pathlib import Path

from labquake._paths import run_file_lock

from ..experiments import FAULT_KINDS
from ..scenes import load_scene
from ._progress import compilation_notice, log_interval
from ._runner import StreamedRunner, check_stop_before_end, checkpoint_path, resume_run
from .triaxial import TriaxialRunner, run_triaxial

__all__ = ["resume", "run_triaxial", "simulate"]

log = logging.getLogger("labquake.solver")


@contextlib.contextmanager
def _progress_lines(progress: bool):
    """Where the ``labquake.solver`` log is not shown at INFO (a plain ``labquake simulate``
    in a batch job: logging not configured), its progress lines go to stderr for the run
    (not passed on as well, so no handler prints them twice); logging configured at INFO,
    or a terminal (with its bar), is left alone."""
    if not progress or sys.stderr.isatty() or log.isEnabledFor(logging.INFO):
        yield
        return
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter("%(message)s"))
    level, propagate = log.level, log.propagate
    log.addHandler(handler)
    log.setLevel(logging.INFO)
    log.propagate = False
    try:
        yield
    finally:
        log.removeHandler(handler)
        log.setLevel(level)
        log.propagate = propagate


def _refuse_replace(path: Path, overwrite: bool) -> None:
    """Nothing at ``path`` is replaced without ``overwrite``: a complete run, a run that
    ``resume`` continues (its checkpoint beside it), any other run file, or a file that is
    not a run file at all (``FileExistsError`` saying which, and the way out)."""
    if overwrite or not path.exists():
        return
    way_out = "pass overwrite=True (CLI --overwrite) to replace it"
    try:
        import h5py

        with h5py.File(path, "r") as f:
            status = f.attrs.get("status", "")
            status = status.decode() if isinstance(status, bytes) else str(status)
    except OSError:
        raise FileExistsError(
            f"{str(path)!r} exists and is not a run file; expected a new path, or {way_out}"
        ) from None
    if status == "complete":
        raise FileExistsError(f"{str(path)!r} holds a complete run; {way_out}")
    if checkpoint_path(path).exists():
        raise FileExistsError(
            f"{str(path)!r} holds a resumable run (status {status or 'none'!r}): "
            f"'labquake simulate --resume {path}' continues it; {way_out}"
        )
    raise FileExistsError(
        f"{str(path)!r} holds a run file (status {status or 'none'!r}, no checkpoint); {way_out}"
    )


def simulate(scene, out_path, progress: bool = True, stop_at=None, overwrite: bool = False) -> Path:
    """Run a scene and write its run file.

    Parameters
    ----------
    scene : Scene, SawcutScene or str
        A scene or a name/path for :func:`load_scene`.  Sawcut and shear scenes run their
        fault (``FaultRunner`` of ``labquake.solver.drivers.fault``), triaxial scenes the
        calibration test (``TriaxialRunner`` of ``labquake.solver.drivers.triaxial``); both
        stream their run file and checkpoint beside it.
    out_path : str or os.PathLike
        Run file to write (netCDF-4: the fault's rows at the root and the groups
        ``history``, ``grains`` and ``interface`` of a fault run; ``history`` and
        ``grains`` of a triaxial one).
    progress : bool
        Progress bar on a terminal; elsewhere a line (simulated time, steps/s, time left;
        events so far in a fault run) through ``logging`` ("labquake.solver") every 30 s
        (``$LABQUAKE_LOG_INTERVAL`` seconds where set), written to stderr when logging is
        not set up to show INFO.  ``False``: neither.
    stop_at : float, optional
        Simulated time [s] at which the run checkpoints and stops (status
        ``"stopped"``; :func:`resume` continues it).
    overwrite : bool
        Replace whatever is at ``out_path``: without it, an existing file — a complete
        run, a resumable one, any other run file or not a run file — is an error
        (``FileExistsError``).

    Returns
    -------
    pathlib.Path
        ``out_path``.

    Notes
    -----
    The file grows as the run goes, a block of rows at a time, and is flushed with the root
    attribute ``status = "running"`` at every checkpoint (``RUN.checkpoint.h5``, after each
    grain snapshot; a triaxial run's also through its isotropic stage), ``"stopped"`` at
    ``stop_at``, ``"failed: <reason>"`` if the run raises or is interrupted, and
    ``"complete"`` at the end: a crashed or killed run leaves a file readable up to its
    last flush, and :func:`resume` continues it from its last checkpoint.
    """
    if isinstance(scene, str | Path):
        scene = load_scene(scene)
    _check_stop_at(stop_at)
    out_path = Path(out_path)
    if progress:  # a bad $LABQUAKE_LOG_INTERVAL is refused before any computing
        log_interval(StreamedRunner.LOG_INTERVAL)
    # the output's folder is made (or refused) before any computing, not after it
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the folder of {str(out_path)!r}: {exc}") from None
    if out_path.is_dir():
        raise ValueError(f"output {str(out_path)!r} is a folder; expected a run file path")
    fault = getattr(scene, "kind", "triaxial") in FAULT_KINDS
    check_stop_before_end(stop_at, scene)
    # one writer per run file, and per checkpoint (RUN.nc's and RUN.h5's share a name)
    with run_file_lock(out_path, "labquake simulate"), _checkpoint_lock(out_path):
        _refuse_replace(out_path, overwrite)
        runner = _runner_for(scene) if fault else TriaxialRunner
        with _progress_lines(progress), compilation_notice(scene.name, progress):
            runner(scene, out_path).run_to(stop_at=stop_at, progress=progress)
        return out_path


def _runner_for(scene) -> type[StreamedRunner]:
    """The runner class of a scene: the fault runner for a kind with a fault, the triaxial
    runner for the triaxial test."""
    if scene.kind in FAULT_KINDS:
        from .fault import FaultRunner

        return FaultRunner
    return TriaxialRunner


def resume(out_path, stop_at=None, progress: bool = True) -> Path:
    """Continue a stopped, failed or killed run (a fault run or a triaxial one) from its
    last checkpoint.

    The finished file's data equal an uninterrupted run's bit for bit (same machine and
    thread count).  ``stop_at`` [s] stops it again there.
    """
    _check_stop_at(stop_at)
    if progress:
        log_interval(StreamedRunner.LOG_INTERVAL)  # a bad $LABQUAKE_LOG_INTERVAL: refused now
    out_path = Path(out_path)
    if not out_path.is_file():  # (no lock file beside a run file that is not there)
        raise FileNotFoundError(f"run file {str(out_path)!r} does not exist: nothing to resume")
    with run_file_lock(out_path, "labquake simulate --resume"), _checkpoint_lock(out_path):
        with _progress_lines(progress), compilation_notice(out_path.stem, progress):
            return resume_run(out_path, _runner_for, stop_at=stop_at, progress=progress)


def _checkpoint_lock(out_path: Path):
    """The lock of a run's checkpoint (:func:`~labquake.solver.drivers._runner.
    checkpoint_path`), taken with its run file's: two run files whose names share a stem
    share a checkpoint, and only one of them is written at a time."""
    return run_file_lock(checkpoint_path(out_path), "labquake simulate (its checkpoint)")


def _check_stop_at(stop_at) -> None:
    """``stop_at`` [s of simulated time]: None, or a finite time > 0."""
    if stop_at is None:
        return
    try:
        value = float(stop_at)
    except (TypeError, ValueError):
        value = math.nan
    if isinstance(stop_at, bool) or not (math.isfinite(value) and value > 0):
        raise ValueError(f"stop_at is {stop_at!r}; expected a simulated time > 0 [s]")
