"""What every streamed run shares: a run file that grows as the run goes, checkpoints, resume.

A :class:`StreamedRunner` (the fault runs' :class:`~labquake.solver.drivers.fault.FaultRunner`,
the triaxial test's :class:`~labquake.solver.drivers.triaxial.TriaxialRunner`) owns a built
run, its stages and a :class:`~labquake.solver.output.writer.RunWriter`.  It buffers the
``history`` rows a block at a time (:attr:`StreamedRunner.HISTORY_BLOCK`), so memory does not
grow with the run; at each checkpoint it flushes the run file, then writes beside it the
simulation's state (:mod:`labquake.solver.output.checkpoint`), its own and the writer's row
counts.  A resumed run (stopped, failed or killed at any moment after its first checkpoint)
refuses a checkpoint of another run, scene or model, cuts the run file back to the
checkpoint's rows and continues with the same bits as an uninterrupted run.

A subclass builds its run and says what its rows are (``_history_row``), what it checkpoints
beyond the simulation (``_runner_state``, ``_restore_runner``), what it does after each
chunk of the stage driver (``_on_chunk``) and what its progress line adds (``_progress_note``).
"""

from __future__ import annotations

import hashlib
import logging
import sys
import time as wallclock
import uuid
import warnings
from pathlib import Path

import numpy as np

from labquake import __version__

from ..integration.stages import run_stages
from ..output.checkpoint import (
    CheckpointMismatch,
    checkpoint_time,
    read_checkpoint,
    restore_simulation,
    simulation_state,
    write_checkpoint,
)
from ..output.datasets import SHEAR_MODULUS_MARBLE
from ..output.writer import RunFileDamaged, RunWriter, check_attrs
from ..scenes import scene_from_toml, scene_to_toml
from ._progress import log_interval, projection, say

__all__ = ["StreamedRunner", "checkpoint_path", "refuse_foreign_checkpoint", "resume_run"]

log = logging.getLogger("labquake.solver")


def checkpoint_path(out_path) -> Path:
    """Where the checkpoint of a run file lives: ``RUN.nc`` -> ``RUN.checkpoint.h5``."""
    out_path = Path(out_path)
    return out_path.with_name(out_path.stem + ".checkpoint.h5")


def sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def refuse_foreign_checkpoint(out_path: Path) -> None:
    """A new run at ``out_path`` deletes the checkpoint beside it, the run it replaces'
    (checkpoint names drop the suffix: ``RUN.nc`` and ``RUN.h5`` share one).  Where that
    checkpoint names another run file that is still there, it is that run's only way to
    resume: refused, naming it."""
    path = checkpoint_path(out_path)
    if not path.exists():
        return
    try:
        import h5py

        with h5py.File(path, "r") as f:
            owner = f.attrs.get("run_file")
    except OSError:
        return  # (not a readable checkpoint: nothing to resume from)
    owner = owner.decode() if isinstance(owner, bytes) else owner
    if owner and owner != out_path.name and (out_path.parent / owner).exists():
        raise FileExistsError(
            f"{str(path)!r} is the checkpoint of {str(out_path.parent / owner)!r}, which it "
            f"resumes; a run at {str(out_path)!r} would share it and delete it: choose a run "
            "file name with another stem"
        )


class StreamedRunner:
    """A built run, its stages and its run file (see the module).

    A subclass sets, before :meth:`_open`: ``scene``, ``out_path``, ``run``, ``sim``,
    ``model``, ``stages``, ``history_vars`` (name -> (units, long name)), ``hash`` (the
    model's, :func:`~labquake.solver.output.checkpoint.model_hash`), ``config_sha256``
    and ``interval`` (the steps between two calls of ``_on_chunk``)."""

    HISTORY_BLOCK = 256  # history rows buffered between appends
    LOG_INTERVAL = 30.0  # [s] of wall time between progress lines off a terminal
    # history variables that may be NaN in a row that is otherwise sound
    MAY_BE_NAN: tuple = ()

    # -- set up ---------------------------------------------------------------------------
    def _open(self, resume: bool) -> None:
        """The run file: a new one (a checkpoint left beside it by the run it replaces is
        deleted first), or the stopped one reopened from its checkpoint."""
        self.hist_rows = {k: [] for k in ("time", *self.history_vars)}
        self.position = None  # (stage, done, total) to resume from
        self.bar = None
        if resume:
            self._restore()
            return
        # (a checkpoint left beside the file belongs to the run it replaces, and goes once
        # the new file is there (a file that cannot be replaced keeps its run's); one that
        # another run file beside it owns, RUN.h5's for RUN.nc, is that run's)
        self.run_id = uuid.uuid4().hex
        attrs = self._attrs()
        check_attrs(attrs)  # (before anything on disk is touched)
        refuse_foreign_checkpoint(self.out_path)
        self.writer = self._new_writer(attrs)
        try:
            checkpoint_path(self.out_path).unlink(missing_ok=True)
        except OSError as exc:
            self.writer.close(f"failed: {type(exc).__name__}: {exc}")
            raise

    def _attrs(self) -> dict:
        """The root attributes of the run file: :meth:`_common_attrs` and the runner's."""
        raise NotImplementedError

    def _common_attrs(self) -> dict:
        """The root attributes every run file of the solver has (CONTRACT.md's required
        ones, the scene, the step, the law's weighting, the run's identity)."""
        s = self.scene
        return {
            "schema_version": "1",
            "source": "labquake.solver",
            "shear_modulus": SHEAR_MODULUS_MARBLE,
            "out_of_plane_width": 1.0,
            "density": s.density,
            "scene": s.name,
            "config": scene_to_toml(s),
            "seed": int(s.seed),
            "loading_velocity": s.plate_velocity,
            "time_step": self.sim.dt,
            "damping": self.sim.damping,
            "czm_weighting": s.czm_weighting,
            "n_grains": int(self.model.n_grains),
            "labquake_version": __version__,
            # the checkpoints carry it too: a resume from another run's is refused
            "run_id": self.run_id,
        }

    def _new_writer(self, attrs: dict) -> RunWriter:
        raise NotImplementedError

    # -- rows -----------------------------------------------------------------------------
    def _history_row(self, stage) -> dict:
        """The ``history`` row of the state now: ``time`` and every history variable."""
        raise NotImplementedError

    def _record(self, stage) -> None:
        """A ``history`` row, buffered; a non-finite value (but those of
        :attr:`MAY_BE_NAN`) stops the run, naming it."""
        sim = self.sim
        values = self._history_row(stage)
        bad = [k for k, v in values.items() if k not in self.MAY_BE_NAN and not np.isfinite(v)]
        if bad:
            raise RuntimeError(
                f"non-finite {bad} at t = {sim.time:.6g} s (step {sim.steps}): the run "
                "blew up (time step too large for the contacts, or a lost body)"
            )
        for key, v in values.items():
            self.hist_rows[key].append(v)
        if len(self.hist_rows["time"]) >= self.HISTORY_BLOCK:  # (memory flat)
            self._flush_history()

    def _flush_history(self) -> None:
        if self.hist_rows["time"]:
            self.writer.append_history(self.hist_rows["time"], self.hist_rows)
            for v in self.hist_rows.values():
                v.clear()

    def _flush_rows(self) -> None:
        """Whatever else the runner buffers, to the writer (the fault runs' station rows)."""

    def _flush_all(self, status: str) -> None:
        self._flush_rows()
        self._flush_history()
        # the contacts the steps could not follow, for the record (counted since t = 0:
        # a checkpoint carries them)
        for key in ("stuck_walks", "dropped_live"):
            self.writer._file.attrs[key] = int(getattr(self.sim, key))
        self.writer.flush(status)

    # -- checkpoints ----------------------------------------------------------------------
    def _runner_state(self) -> dict:
        """What the runner and its run checkpoint beyond the simulation (keys under
        ``runner/``)."""
        return {}

    def _restore_runner(self, state: dict) -> None:
        """Take back what :meth:`_runner_state` wrote (``state``: the whole checkpoint)."""

    def _checkpoint(self, position, status: str) -> None:
        """Flush the run file, then write the state that goes with it."""
        self._flush_all(status)
        state = simulation_state(self.sim)
        state["runner/position"] = np.asarray(position, np.int64)
        for k, v in self._runner_state().items():
            state[f"runner/{k}"] = v
        for k, v in self.writer.rows.items():
            state[f"writer/{k}"] = v
        attrs = {"model_hash": self.hash, "stage": self.run.stage, "status": status,
                 "labquake_version": __version__, "run_id": self.run_id,
                 "run_file": self.out_path.name,
                 "config_sha256": self.config_sha256}  # fmt: skip
        write_checkpoint(checkpoint_path(self.out_path), state, attrs)

    def _restore(self) -> None:
        path = checkpoint_path(self.out_path)
        if not path.exists():
            raise FileNotFoundError(
                f"no checkpoint {str(path)!r} beside {str(self.out_path)!r}: the run stopped "
                f"before its first checkpoint ({self._first_checkpoint()}); run it again"
            )
        state, attrs = read_checkpoint(path)
        import h5py

        with h5py.File(self.out_path, "r") as f:
            run_id = f.attrs.get("run_id")
        run_id = run_id.decode() if isinstance(run_id, bytes) else run_id
        theirs = attrs.get("run_id")
        own = self.config_sha256
        if run_id != theirs or attrs.get("config_sha256", own) != own:
            owner = attrs.get("run_file", "an earlier labquake's run")
            raise CheckpointMismatch(
                f"checkpoint {str(path)!r} belongs to another run ({owner!r}, run_id "
                f"{theirs or 'none'}; {self.out_path.name!r} has {run_id or 'none'}, or "
                "another scene): resuming from it would continue that run's state in this "
                f"file. This run's checkpoint is gone: simulate {self.out_path.name!r} again"
            )
        # (a run begun before run_ids: one now, written into its file below)
        self.run_id = run_id or uuid.uuid4().hex
        if attrs["model_hash"] != self.hash:
            raise CheckpointMismatch(
                f"checkpoint {str(path)!r} belongs to another model (hash "
                f"{attrs['model_hash'][:12]}, rebuilt {self.hash[:12]}): the scene, seed or "
                "labquake version differ from the stopped run's"
            )
        resumed_with = None
        if str(attrs.get("labquake_version", __version__)) != __version__:
            resumed_with = __version__
            warnings.warn(
                f"resuming {self.out_path.name!r}, checkpointed by labquake "
                f"{attrs['labquake_version']}, with labquake {__version__}: its data after "
                "the checkpoint may differ from an uninterrupted run's (the run file records "
                "'resumed_with_version')", UserWarning, stacklevel=4)  # fmt: skip
        restore_simulation(self.sim, state)
        self.run.stage = attrs["stage"]
        self._restore_runner(state)
        self.position = tuple(int(v) for v in state["runner/position"])
        rows = {k: int(state[f"writer/{k}"]) for k in ("fault", "history", "grains",
                                                      "interface")}  # fmt: skip
        self.writer = RunWriter.reopen(self.out_path, self.history_vars, rows)
        if run_id is None:
            self.writer._file.attrs["run_id"] = self.run_id
        if resumed_with is not None:
            self.writer._file.attrs["resumed_with_version"] = resumed_with

    def _first_checkpoint(self) -> str:
        """Where the first checkpoint comes (what a failed resume says the run missed)."""
        return "the first grain snapshot"

    # -- the loop -------------------------------------------------------------------------
    def _on_chunk(self, run_, stage, done, total, stop_at) -> bool:
        """After every chunk of the stage driver: rows, snapshots and checkpoints when due,
        progress; True stops the run (at ``stop_at``)."""
        raise NotImplementedError

    def _stops(self, run_, stage, total):
        """The steps of ``stage`` at which a chunk must end (its snapshots)."""
        return []

    def _planned_end(self) -> float:
        """The simulated time [s] at which the run is planned to end (at the latest)."""
        return latest_end(self.scene)[0]

    def _progress_note(self) -> str:
        """What the progress line and the bar say beside the time and steps."""
        return ""

    def _stop_here(self, position, stop_at) -> bool:
        """At ``stop_at``: a checkpoint with status ``stopped``; True then."""
        sim = self.sim
        if stop_at is not None and sim.time >= stop_at - 0.5 * sim.dt:
            self._checkpoint(position, "stopped")
            return True
        return False

    def _progress(self, stage) -> None:
        """A tqdm bar on a terminal; elsewhere (a batch job, a notebook log) a line through
        ``logging`` every LOG_INTERVAL (30 s; ``$LABQUAKE_LOG_INTERVAL`` where set): simulated
        time and the stage, steps/s, what :meth:`_progress_note` adds, the projected end.
        The rate, and the end projected from it, are measured from the end of the first
        chunk of this call (its numba compilation left out), so the first line comes after
        the second chunk; the bar's time left too (tqdm's own counts the compilation)."""
        if not self.show_progress:
            return
        sim, now = self.sim, wallclock.perf_counter()
        end = self._planned_end()
        note = self._progress_note()
        left = None
        if sim.steps > self._steps0 and self._rate_from is None:
            # the rate is measured from the end of the first chunk on: that chunk holds
            # numba's compilation of the kernels (minutes on a cold cache), which the steps
            # to come do not pay
            self._rate_from = (now, sim.time, sim.steps)
        elif self._rate_from is not None:
            wall0, time0, steps0 = self._rate_from
            elapsed = max(now - wall0, 1e-9)
            rate = (sim.time - time0) / elapsed
            left = (end - sim.time) / rate if rate > 0 else float("inf")
        if self.bar is not None:
            self.bar.n = round(min(sim.time / end, 1.0) * 1e6) / 1e6 * self.bar.total
            self.bar.set_postfix_str(f"t={sim.time * 1e6:.2f} us ({stage.name})"
                                     + (f", {note}" if note else "")
                                     + ("" if left is None else f", {_left(left)} left"),
                                     refresh=False)  # fmt: skip
            self.bar.refresh()
            return
        if left is None:
            return  # (no rate yet: nothing to project)
        if now - self._last_log < self._log_every:
            return
        log.info("%s: t = %.4g of %.4g s (%s), %d steps (%.0f steps/s), %sabout %.0f s left",
                 self.scene.name, sim.time, end, stage.name, sim.steps,
                 (sim.steps - steps0) / elapsed, f"{note}, " if note else "",
                 max(left, 0.0))  # fmt: skip
        self._last_log = now

    def run_to(self, stop_at=None, progress=True) -> str:
        """Advance to the end (status ``complete``) or to ``stop_at`` [s] (``stopped``)."""
        t_wall = wallclock.perf_counter()
        self.show_progress = bool(progress)
        if self.show_progress:
            self._log_every = log_interval(self.LOG_INTERVAL)
        self._last_log = t_wall
        self._steps0 = self.sim.steps
        self._rate_from = None  # (wall time, simulated time, steps) after the first chunk
        if self.show_progress:  # the steps to go and their projected wall time, first
            sim, end = self.sim, self._planned_end()
            say(projection(self.scene.name, max(end - sim.time, 0.0) / sim.dt,
                           self.model.n_grains, sim.dt, end, sim.time))  # fmt: skip
        if progress and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(desc=self.scene.name, total=1.0,
                            bar_format="{l_bar}{bar}| {elapsed} {postfix}")  # fmt: skip
        try:
            stopped = run_stages(
                self.run, self.stages, self.interval,
                on_sample=lambda *a: self._on_chunk(*a, stop_at), stops=self._stops,
                start=self.position,
            )  # fmt: skip
        except BaseException as exc:
            status = f"failed: {type(exc).__name__}: {exc}"
            self._flush_all(status)
            self.writer.close(status)
            raise
        finally:
            if self.bar is not None:
                self.bar.close()
        if stopped is not None:
            self.writer.close("stopped")
            return "stopped"
        self._flush_all("complete")
        self.writer.close("complete")
        self._warn_lost_contacts()
        if stop_at is not None:  # (a run whose end is known only once it is there)
            warnings.warn(
                f"{self.scene.name}: stop_at = {float(stop_at)!r} s came after the run's "
                f"end at t = {self.sim.time:.6g} s: the run is complete", UserWarning,
                stacklevel=2,
            )  # fmt: skip
        if self.show_progress:
            log.info("%s: %d steps in %.1f s", self.scene.name, self.sim.steps,
                     wallclock.perf_counter() - t_wall)  # fmt: skip
        return "complete"

    def _warn_lost_contacts(self) -> None:
        """Say what the run's contacts could not follow (the run file's ``stuck_walks``
        and ``dropped_live``): their forces were wrong for a step or more."""
        stuck, dropped = int(self.sim.stuck_walks), int(self.sim.dropped_live)
        if stuck or dropped:
            warnings.warn(
                f"{self.scene.name}: {stuck} contact updates stopped their segment walk "
                f"after 64 segments (a node faster than the walk: its force that step was "
                f"its old segment's) and {dropped} live contacts were left out by a "
                "rebuild (their forces lost); the run file records both (attributes "
                "'stuck_walks' and 'dropped_live'); a smaller time_step lowers both",
                UserWarning, stacklevel=3,
            )  # fmt: skip


def _left(seconds: float) -> str:
    """A time left for the bar: "42 s", "12 min", "3.5 h", "?" (no rate)."""
    if not seconds < float("inf"):
        return "?"
    seconds = max(seconds, 0.0)
    if seconds < 120:
        return f"{seconds:.0f} s"
    if seconds < 7200:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def latest_end(scene) -> tuple[float, str]:
    """The latest simulated time [s] at which a scene's run ends, and what sets it: its
    ``t_end``; a triaxial scene without one, its whole isotropic stage and the axial strain
    ``axial_strain_max`` at the plate's velocity (an isotropic stage that comes to rest
    sooner ends it sooner)."""
    if scene.t_end is not None:
        return float(scene.t_end), f"the scene's t_end = {float(scene.t_end)!r} s"
    end = scene.isotropic_duration + scene.axial_strain_max * scene.height / scene.plate_velocity
    return end, (f"the latest end of the run, {end!r} s (isotropic_duration + "
                 "axial_strain_max x height / plate_velocity)")  # fmt: skip


def check_stop_before_end(stop_at, scene) -> None:
    """A stop at or after the scene's (latest) end would never happen: refused, not
    ignored."""
    if stop_at is None:
        return
    end, what = latest_end(scene)
    if float(stop_at) >= end:
        raise ValueError(f"stop_at is {float(stop_at)!r} s, at or after {what}, where the run "
                         "ends anyway; expected a stop before it (or none)")  # fmt: skip


def resume_run(out_path, runner_for, stop_at=None, progress: bool = True) -> Path:
    """Continue a stopped, failed or killed run from its last checkpoint: its scene read
    back from the run file's ``config``, its runner ``runner_for(scene)`` (a
    :class:`StreamedRunner` subclass) built on it with ``resume=True``."""
    import h5py

    out_path = Path(out_path)
    if not out_path.is_file():
        raise FileNotFoundError(f"run file {str(out_path)!r} does not exist: nothing to resume")
    try:
        with h5py.File(out_path, "r") as f:
            config = f.attrs.get("config")
            status = f.attrs.get("status", "")
    except OSError as exc:
        raise RunFileDamaged(
            f"run file {str(out_path)!r} cannot be read as HDF5 ({exc}): it is damaged "
            "(cut short by a full disk or an interrupted copy?) or not a run file"
        ) from None
    if config is None:
        raise ValueError(f"{str(out_path)!r} has no 'config' attribute: not a run file that "
                         "labquake simulate wrote")  # fmt: skip
    config = config.decode() if isinstance(config, bytes) else str(config)
    status = status.decode() if isinstance(status, bytes) else str(status)
    if status == "complete":
        raise ValueError(f"{str(out_path)!r} is a complete run: nothing to resume")
    scene = scene_from_toml(config, where=f"config of {str(out_path)!r}")
    check_stop_before_end(stop_at, scene)
    if stop_at is not None:
        path = checkpoint_path(out_path)
        if path.is_file():  # (none: the runner says so)
            t = checkpoint_time(path)
            if float(stop_at) <= t:
                raise ValueError(
                    f"stop_at is {float(stop_at)!r} s, at or before the time of the "
                    f"checkpoint the run resumes from ({t!r} s, {str(path)!r}); expected a "
                    "stop after it (or none)"
                )
    runner = runner_for(scene)(scene, out_path, resume=True)
    runner.run_to(stop_at=stop_at, progress=progress)
    return out_path
