"""``simulate(scene, out_path)``: run a scene and write its run file."""

from __future__ import annotations

import contextlib
import logging
import math
import sys
import time as wallclock
from pathlib import Path

import numpy as np

from labquake._paths import run_file_lock

from ..experiments import FAULT_KINDS
from ..experiments.triaxial import TriaxialRun, grain_damage
from ..integration.stages import Loading, run_stages
from ..output import HISTORY_VARIABLES, grains_dataset, history_dataset, write_triaxial_run
from ..scenes import Scene, load_scene
from ._progress import compilation_notice, log_interval, projection, say

__all__ = ["resume", "run_triaxial", "simulate"]

log = logging.getLogger("labquake.solver")
# [s] of wall time between progress lines off a terminal, as FaultRunner.LOG_INTERVAL
# (module attribute: a test patches it to see a line at once)
LOG_INTERVAL = 30.0
def _record(run: TriaxialRun, records):
    sim = run.sim
    e = sim.energies()
    eps1, eps_v = run.strains()
    s1 = run.sigma1()
    values = {
        "time": sim.time,
        "sigma1": s1,
        "sigma3": run.scene.sigma3,
        "axial_strain": eps1,
        "volumetric_strain": eps_v,
        "differential_stress": s1 - run.scene.sigma3,
        "energy_residual": e["residual"],
        "stage": 0.0 if run.stage == "isotropic" else 1.0,
        "broken_fraction": sim.broken_fraction(),
    }
    for key in ("kinetic_energy", "strain_energy", "membrane_strain_energy", "damping_work",
                "damage_work", "friction_work", "membrane_friction_work", "pressure_work",
                "external_work"):  # fmt: skip
        values[key] = e[key]
    if not all(np.isfinite(v) for v in values.values()):
        raise RuntimeError(f"non-finite state at t = {sim.time:.6g} s: {values}")
    for key, v in values.items():
        records[key].append(v)


def run_triaxial(scene: Scene, progress: bool = True, checkpoint=None):
    """Run the two stages; returns ``(run, history_records, snapshots)``.

    ``checkpoint(run, records, snapshots, status)``, if given, is called after every grain
    snapshot with ``status="running"`` and, if the run raises (or is interrupted), once
    with ``status="failed: ..."`` before the exception propagates.
    """
    run = TriaxialRun(scene)
    try:
        return _run_stages(run, scene, progress, checkpoint)
    except BaseException as exc:
        if checkpoint is not None and getattr(run, "_records", None) is not None:
            checkpoint(run, run._records, run._snaps, f"failed: {type(exc).__name__}: {exc}")
        raise


def _run_stages(run, scene, progress, checkpoint):
    sim = run.sim
    interval = max(1, round(scene.history_interval / scene.time_step))
    records = {k: [] for k in ("time", *HISTORY_VARIABLES)}
    snaps = {"time": [], "x": [], "y": [], "damage": []}
    run._records, run._snaps = records, snaps  # what a failure checkpoint writes
    g = run.model.n_grains
    bar = None
    # off a terminal: a line through logging every LOG_INTERVAL s, as the fault runs write
    log_lines = progress and not sys.stderr.isatty()
    every = log_interval(LOG_INTERVAL) if log_lines else math.inf
    clock = {"wall": wallclock.perf_counter(), "sim": sim.time, "steps": sim.steps}
    clock["last"] = clock["wall"]
    planned_end = scene.t_end if scene.t_end is not None else (
        scene.isotropic_duration + scene.axial_strain_max * scene.height / scene.plate_velocity
    )  # fmt: skip

    def log_progress(stage):
        now = wallclock.perf_counter()
        if now - clock["last"] < every:
            return
        clock["last"] = now
        wall = max(now - clock["wall"], 1e-9)
        rate = (sim.time - clock["sim"]) / wall
        left = (planned_end - sim.time) / rate if rate > 0 else float("inf")
        log.info("%s: t = %.4g of %.4g s (%s), %d steps (%.0f steps/s), about %.0f s left",
                 scene.name, sim.time, planned_end, stage.name, sim.steps,
                 (sim.steps - clock["steps"]) / wall, max(left, 0.0))  # fmt: skip

    def snapshot():
        snaps["time"].append(sim.time)
        snaps["x"].append(run.model.body_q[:g, 0].copy())
        snaps["y"].append(run.model.body_q[:g, 1].copy())
        snaps["damage"].append(grain_damage(run.model, sim.bond_damage(), sim.node_bonded))

    def snapshot_steps(run, stage, total):
        if not isinstance(stage, Loading):
            return []
        return np.linspace(0, total, max(scene.n_snapshots, 2)).round().astype(int)[1:]

    def on_sample(run, stage, done, total):
        nonlocal bar
        loading = isinstance(stage, Loading)
        if log_lines and done > 0:
            log_progress(stage)
        if done == 0:
            if not loading:
                _record(run, records)
                return
            snapshot()  # the reference state of the axial stage
            if progress and sys.stderr.isatty():
                from tqdm import tqdm

                bar = tqdm(total=total, desc=f"{scene.name} sigma3={scene.sigma3 / 1e6:g} MPa",
                           unit="step")  # fmt: skip
            return
        _record(run, records)
        if loading:
            if done in marks(stage, total):
                snapshot()
                if checkpoint is not None and done < total:
                    checkpoint(run, records, snaps, "running")
            if bar is not None:
                bar.n = done
                bar.refresh()

    cache = {}

    def marks(stage, total):
        if stage not in cache:
            cache[stage] = set(snapshot_steps(run, stage, total))
        return cache[stage]

    if progress:  # the steps to go and their projected wall time, first
        say(projection(scene.name, planned_end / sim.dt, g, sim.dt, planned_end))
    run_stages(run, run.stages(), interval, on_sample=on_sample, stops=snapshot_steps)
    if bar is not None:
        bar.close()
    if log_lines:
        log.info("%s: %d steps in %.1f s", scene.name, sim.steps,
                 wallclock.perf_counter() - clock["wall"])  # fmt: skip
    return run, records, snaps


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
    from .fault import checkpoint_path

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
        A scene or a name/path for :func:`load_scene`.  Sawcut scenes run the fault
        (``run_fault`` of ``labquake.solver.drivers.fault``), streaming their run file.
    out_path : str or os.PathLike
        Run file to write (netCDF-4, groups ``history`` and ``grains``).
    progress : bool
        Progress bar on a terminal; elsewhere a line (simulated time, steps/s, time left;
        events so far in a fault run) through ``logging`` ("labquake.solver") every 30 s
        (``$LABQUAKE_LOG_INTERVAL`` seconds where set), written to stderr when logging is
        not set up to show INFO.  ``False``: neither.
    stop_at : float, optional
        Simulated time [s] at which a fault run checkpoints and stops (status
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
    The file is rewritten (atomically) at every grain snapshot with the root attribute
    ``status = "running"``, and with ``"failed: <reason>"`` if the run raises or is
    interrupted, so a crashed or killed run leaves a readable file; ``"complete"`` at the end.
    """
    if isinstance(scene, str | Path):
        scene = load_scene(scene)
    _check_stop_at(stop_at)
    out_path = Path(out_path)
    if progress:
        log_interval(LOG_INTERVAL)  # a bad $LABQUAKE_LOG_INTERVAL is refused before any computing
    # the output's folder is made (or refused) before any computing, not after it
    try:
        out_path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ValueError(f"cannot create the folder of {str(out_path)!r}: {exc}") from None
    if out_path.is_dir():
        raise ValueError(f"output {str(out_path)!r} is a folder; expected a run file path")
    fault = getattr(scene, "kind", "triaxial") in FAULT_KINDS
    if stop_at is not None and not fault:
        raise ValueError("stop_at: the triaxial scenes do not checkpoint yet (fault runs do)")
    from .fault import check_stop_before_end

    check_stop_before_end(stop_at, scene.t_end)
    # one writer per run file, and per checkpoint (RUN.nc's and RUN.h5's share a name)
    with run_file_lock(out_path, "labquake simulate"), _checkpoint_lock(out_path, fault):
        _refuse_replace(out_path, overwrite)
        if fault:
            from .fault import run_fault

            with _progress_lines(progress), compilation_notice(scene.name, progress):
                return run_fault(scene, out_path, progress=progress, stop_at=stop_at)
        return _simulate_triaxial(scene, out_path, progress)


def _simulate_triaxial(scene, out_path: Path, progress: bool) -> Path:
    """The triaxial branch of :func:`simulate`, its run file locked."""

    def write(run, records, snaps, status):
        # a complete, readable file at every checkpoint: a killed run loses at most the
        # time since the last snapshot, a failed one writes what it had
        g = run.model.n_grains
        n = min(len(v) for v in records.values())
        history = history_dataset({k: v[:n] for k, v in records.items()})
        grains = None
        k = min(len(v) for v in snaps.values())  # an interrupted snapshot is left out
        if k:
            grains = grains_dataset(
                snaps["time"][:k], snaps["x"][:k], snaps["y"][:k], snaps["damage"][:k],
                run.model.body_mass[:g] / scene.density,
            )  # fmt: skip
        write_triaxial_run(out_path, scene, g, history, grains, status=status)

    with _progress_lines(progress), compilation_notice(scene.name, progress):
        run, records, snaps = run_triaxial(scene, progress=progress, checkpoint=write)
    write(run, records, snaps, "complete")
    return out_path


def resume(out_path, stop_at=None, progress: bool = True) -> Path:
    """Continue a stopped, failed or killed fault run from its last checkpoint.

    The finished file's data equal an uninterrupted run's bit for bit (same machine and
    thread count).  ``stop_at`` [s] stops it again there.
    """
    from .fault import resume_fault

    _check_stop_at(stop_at)
    if progress:
        log_interval(LOG_INTERVAL)  # a bad $LABQUAKE_LOG_INTERVAL is refused before any computing
    out_path = Path(out_path)
    if not out_path.is_file():  # (no lock file beside a run file that is not there)
        raise FileNotFoundError(f"run file {str(out_path)!r} does not exist: nothing to resume")
    with run_file_lock(out_path, "labquake simulate --resume"), _checkpoint_lock(out_path):
        with _progress_lines(progress), compilation_notice(out_path.stem, progress):
            return resume_fault(out_path, stop_at=stop_at, progress=progress)


def _checkpoint_lock(out_path: Path, fault: bool = True):
    """The lock of a fault run's checkpoint (:func:`~labquake.solver.drivers.fault.
    checkpoint_path`), taken with its run file's: two run files whose names share a stem
    share a checkpoint, and only one of them is written at a time."""
    if not fault:
        return contextlib.nullcontext()
    from .fault import checkpoint_path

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
