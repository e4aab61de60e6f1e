"""A fault run: a sawcut scene through its stages, streamed to a run file.

``run_fault(scene, out_path)`` (and ``resume_fault(out_path)``) builds the
:class:`~labquake.solver.experiments.sawcut.SawcutRun`, puts fault stations on the lower frontier
(:mod:`labquake.solver.output.stations`), runs the isotropic and loading stages with the
stage driver and streams the fault kinematics (every ``output_interval``), the history
(every ``history_interval``) and grain snapshots to the run file through
:class:`~labquake.solver.output.writer.RunWriter`, buffering one block of rows at a time, so
memory does not grow with the run. The history holds σ1 (the upper plate's force over the
sample width), σ3, the axial strain of the sample, the apparent friction (Eqs. 1-3 at θ =
60°), the fault friction (Eq. 6 from the stations), the monitored fault angle and the energy
budget.

Checkpoints (:mod:`labquake.solver.output.checkpoint`) are written to ``RUN.checkpoint.h5``
right after every grain snapshot's flush and at ``stop_at``; a resumed run (stopped, failed
or killed at any moment) continues from the last one, after cutting the run file back to its
row counts, and produces the same bits as an uninterrupted run.
"""

from __future__ import annotations

import hashlib
import logging
import math
import sys
import time as wallclock
import uuid
import warnings
from pathlib import Path

import numpy as np

from labquake import __version__

from ..experiments import FAULT_KINDS, RUNS
from ..experiments._common import grain_damage
from ..integration.stages import Confinement, Loading, run_stages
from ..output.checkpoint import (
    checkpoint_time,
    model_hash,
    read_checkpoint,
    restore_simulation,
    simulation_state,
    write_checkpoint,
)
from ..output.datasets import SHEAR_MODULUS_MARBLE
from ..output.profiles import FaultProfiles
from ..output.stations import StationSampler, build_stations
from ..output.writer import RunFileDamaged, RunWriter, check_attrs
from ..scenes import scene_from_toml, scene_to_toml
from ._progress import log_interval, projection, say

__all__ = ["FAULT_HISTORY", "checkpoint_path", "resume_fault", "run_fault"]

log = logging.getLogger("labquake.solver")

FAULT_HISTORY = {
    "sigma1": ("Pa", "axial stress: upper plate force over the sample width (compression > 0)"),
    "sigma3": ("Pa", "confining stress"),
    "axial_strain": ("1", "shortening of the sample from the start of loading"),
    "friction_apparent": ("1", "apparent friction from sigma1 and sigma3 at 60 deg (Eqs. 1-3)"),
    "friction_fault": ("1", "fault friction from the stations (Eq. 6)"),
    "fault_angle": ("deg", "monitored fault angle (least-squares line of the lower frontier)"),
    "kinetic_energy": ("J/m", "kinetic energy per width"),
    "strain_energy": ("J/m", "elastic energy in contacts and continua per width"),
    "damping_work": ("J/m", "work of the contact, Rayleigh and global damping per width"),
    "damage_work": ("J/m", "work dissipated in the cohesive contacts per width"),
    "friction_work": ("J/m", "work dissipated by sample-block friction per width"),
    "radiated_work": ("J/m", "energy absorbed by the absorbing layers and dashpots per width"),
    "external_work": ("J/m", "work of the plates and of the confining pressure per width"),
    "energy_residual": ("J/m", "energy balance residual (should be ~0)"),
    "broken_fraction": ("1", "fraction of the initial grain bonds that are broken"),
    "stage": ("1", "loading stage (0 isotropic, 1 loading)"),
}


def wave_speeds(youngs_modulus, poisson_ratio, density) -> dict:
    """Plane-strain P- and S-wave speeds of the sample's continuum [m/s], as run-file
    attributes (detection reports a rupture velocity above ``p_wave_speed`` as unresolved)."""
    e, nu, rho = float(youngs_modulus), float(poisson_ratio), float(density)
    return {
        "p_wave_speed": math.sqrt(e * (1 - nu) / ((1 + nu) * (1 - 2 * nu) * rho)),
        "s_wave_speed": math.sqrt(e / (2 * (1 + nu) * rho)),
    }


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode()).hexdigest()


def _refuse_foreign_checkpoint(out_path: Path) -> None:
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


def checkpoint_path(out_path) -> Path:
    """Where the checkpoint of a run file lives: ``RUN.nc`` -> ``RUN.checkpoint.h5``."""
    out_path = Path(out_path)
    return out_path.with_name(out_path.stem + ".checkpoint.h5")


class FaultRunner:
    """A sawcut scene built, its stations placed, its run file open; :meth:`run` advances
    it (to the end or to ``stop_at``)."""

    BLOCK = 256  # fault rows buffered between appends
    HISTORY_BLOCK = 256  # history rows buffered between appends
    LOG_INTERVAL = 30.0  # [s] of wall time between progress lines off a terminal

    def __init__(self, scene, out_path, resume: bool = False):
        self.scene = scene
        self.out_path = Path(out_path)
        self.spec = spec = scene.spec()
        if scene.kind not in FAULT_KINDS:
            raise ValueError(f"scene kind {scene.kind!r} has no fault; expected one of "
                             f"{FAULT_KINDS}")  # fmt: skip
        self.run = run = RUNS[scene.kind](spec, time_step=None)
        self.history_vars = {**FAULT_HISTORY, **getattr(run, "HISTORY", {})}
        sim = self.sim = run.sim
        bound = run.step_bound
        if scene.time_step <= 0.8 * bound:
            sim.dt = scene.time_step
        elif not resume:
            log.warning("time_step %.3g s is above 0.8 x the stable bound %.3g s; using %.3g s",
                        scene.time_step, bound, sim.dt)  # fmt: skip
        dt = sim.dt
        self.every = max(1, round((scene.output_interval or 100 * dt) / dt))
        self.hist_every = max(
            1, round((scene.history_interval or 10 * self.every * dt) / (self.every * dt))
        )
        self.snap_every = scene.snapshot_interval or scene.t_end / 20
        g = run.geometry
        m = self.model = run.model
        self.stations = build_stations(m, run.lower, run.upper, g["origin"],
                                       scene.fault_angle_deg,
                                       scene.station_spacing or spec.grain_size)  # fmt: skip
        self.period = float(m.period)
        self.hash = model_hash(m)
        self.config_sha256 = _sha256(scene_to_toml(scene))  # (the checkpoints carry it)
        d, tk = spec.grain_size, spec.layer_thickness
        self.profiles = FaultProfiles(tk, 0.5 * d)
        gv = m.vert_body[m.vert_body < m.n_grains]
        self.vertex_ptr = np.concatenate([[0], np.cumsum(np.bincount(gv, minlength=m.n_grains))])
        self.grain_area = m.body_mass[: m.n_grains] / scene.density
        self.prev = {"q": m.body_q[: m.n_grains, :2].copy(), "time": 0.0}
        # the time loop samples the stations into these buffers (every `every` steps of the
        # global step count) and hands them over when full
        self.sampler = StationSampler(self.stations, self.every, self.period, self.BLOCK,
                                      on_full=self._flush_fault)  # fmt: skip
        sim.sampler = self.sampler
        self.digested = 0  # buffer rows already counted in the state below
        self.hist_rows = {k: [] for k in ("time", *self.history_vars)}
        self.state = {"samples": 0, "next_snapshot": 0.0, "friction": np.nan,
                      "angle": float(scene.fault_angle_deg), "mean_slip": 0.0, "events": 0,
                      "slipping": 0}  # fmt: skip
        # progress: an "event so far" is a sample where the fault's peak slip rate rises above
        # 5 x the loading velocity (the catalogue's default threshold)
        self.event_rate = 5.0 * spec.plate_velocity
        self.stages = [
            Confinement(
                max_duration=scene.isotropic_duration,
                tolerance=scene.isotropic_tolerance,
                rest_speed=1e-3 * spec.plate_velocity,
                damping=scene.isotropic_damping or run.default_isotropic_damping(),
            ),
            Loading(t_end=scene.t_end, velocity=spec.plate_velocity),
        ]
        self.position = None  # (stage, done, total) to resume from
        self.bar = None
        if resume:
            self._restore()
        else:
            # (uncompressed, the writer's default: kill-safe up to the last flush, RunWriter)
            # (a checkpoint left beside the file belongs to the run it replaces: resuming
            # from it would cut this one back to that one's rows, so it goes first; one
            # that another run file beside it owns, RUN.h5's for RUN.nc, is that run's)
            self.run_id = uuid.uuid4().hex
            attrs = self._attrs()
            check_attrs(attrs)  # (before anything on disk is touched)
            _refuse_foreign_checkpoint(self.out_path)
            checkpoint_path(self.out_path).unlink(missing_ok=True)
            self.writer = RunWriter(
                self.out_path, self.stations.x, attrs, self.history_vars,
                n_grains=m.n_grains, grain_area=self.grain_area, z=self.profiles.z,
                grain_vertex_ptr=self.vertex_ptr,
            )  # fmt: skip

    def _attrs(self):  # the root attributes of the run file
        s, g, m = self.scene, self.run.geometry, self.model
        return {
            "schema_version": "1",
            "source": "labquake.solver",
            "shear_modulus": SHEAR_MODULUS_MARBLE,
            "out_of_plane_width": 1.0,
            "density": s.density,
            "youngs_modulus": s.youngs_modulus,
            "poisson_ratio": s.poisson_ratio,
            **wave_speeds(s.youngs_modulus, s.poisson_ratio, s.density),
            "scene": s.name,
            "config": scene_to_toml(s),
            "seed": int(s.seed),
            **(
                {"normal_stress_applied": s.normal_stress}
                if s.kind == "shear"
                else {"sigma3": s.sigma3}
            ),
            "fault_angle_deg": s.fault_angle_deg,
            "fault_length": float(g["fault_length"]),
            "loading_velocity": s.plate_velocity,
            "time_step": self.sim.dt,
            "time_step_requested": s.time_step,
            "damping": self.sim.damping,
            "czm_weighting": s.czm_weighting,
            # the loading blocks' material (the shear scene's blocks share the sample's ν)
            "block_youngs_modulus": float(self.run.block_material.youngs_modulus),
            "block_poisson_ratio": float(self.run.block_material.poisson_ratio),
            "n_grains": int(m.n_grains),
            "labquake_version": __version__,
            # the checkpoints carry it too: a resume from another run's is refused
            "run_id": self.run_id,
        }

    # -- sampling ---------------------------------------------------------------------------
    def _digest(self):
        """Count the buffer's new rows: the fault state (friction, angle, mean slip of the
        last sample) and the events so far (rows where the peak slip rate rises above
        5 V)."""
        sp = self.sampler
        k = int(sp.count[0])
        for r in range(self.digested, k):
            rate = sp.rate[r]
            slipping = int(np.isfinite(rate).any() and np.nanmax(rate) > self.event_rate)
            self.state["events"] += int(slipping and not self.state["slipping"])
            self.state["slipping"] = slipping
        if k > self.digested:
            slip = sp.slip[k - 1]
            self.state["friction"] = float(sp.mu[k - 1])
            self.state["angle"] = float(np.degrees(sp.theta[k - 1]))
            self.state["mean_slip"] = (float(np.nanmean(slip)) if np.isfinite(slip).any()
                                       else np.nan)  # fmt: skip
            self.state["samples"] += k - self.digested
        self.digested = k

    def _flush_fault(self):
        self._digest()
        sp = self.sampler
        k = int(sp.count[0])
        if k:
            self.writer.append_fault(sp.time[:k], {"slip_rate": sp.rate[:k], "slip": sp.slip[:k],
                                                   "shear_stress": sp.shear[:k],
                                                   "normal_stress": sp.normal[:k]})  # fmt: skip
        sp.count[0] = 0
        self.digested = 0

    def _record(self, stage):
        sim, run = self.sim, self.run
        e = sim.energies()
        values = {
            "time": sim.time, **run.loading_history(),
            "friction_fault": self.state["friction"], "fault_angle": self.state["angle"],
            "kinetic_energy": e["kinetic_energy"], "strain_energy": e["strain_energy"],
            "damping_work": e["damping_work"], "damage_work": e["damage_work"],
            "friction_work": e["friction_work"], "radiated_work": e["absorbed_work"],
            "external_work": e["external_work"], "energy_residual": e["residual"],
            "broken_fraction": sim.broken_fraction(),
            "stage": 0.0 if isinstance(stage, Confinement) else 1.0,
        }  # fmt: skip
        bad = [k for k, v in values.items()
               if k not in ("friction_fault", "friction_apparent")
               and not np.isfinite(v)]  # fmt: skip
        if bad:
            raise RuntimeError(
                f"non-finite {bad} at t = {sim.time:.6g} s (step {sim.steps}): the run "
                "blew up (time step too large for the contacts, or a lost body)"
            )
        for key, v in values.items():
            self.hist_rows[key].append(v)
        if len(self.hist_rows["time"]) >= self.HISTORY_BLOCK:  # (memory flat)
            self._flush_history()

    def _flush_history(self):
        if self.hist_rows["time"]:
            self.writer.append_history(self.hist_rows["time"], self.hist_rows)
            for v in self.hist_rows.values():
                v.clear()

    def _flush_all(self, status):
        self._flush_fault()
        self._flush_history()
        # the contacts the steps could not follow, for the record (counted since t = 0:
        # a checkpoint carries them)
        for key in ("stuck_walks", "dropped_live"):
            self.writer._file.attrs[key] = int(getattr(self.sim, key))
        self.writer.flush(status)

    def _snapshot(self):
        m, sim, st = self.model, self.sim, self.stations
        g = m.n_grains
        damage = grain_damage(m, sim.bond_damage(), sim.node_bonded)
        verts = m.vertex_positions()[: self.vertex_ptr[-1]]
        self.writer.append_grains(sim.time, m.body_q[:g, 0], m.body_q[:g, 1], damage, verts)
        # profiles across the fault plane, midway between the frontiers, at the monitored angle
        th = np.radians(self.state["angle"])
        t_hat, n_hat = np.array([np.cos(th), np.sin(th)]), np.array([-np.sin(th), np.cos(th)])
        lo = m.point_q[st.lower_chain].mean(axis=0)
        up = m.point_q[st.upper_chain].mean(axis=0)
        plane = lo + 0.5 * ((up - lo) @ n_hat) * n_hat
        c = m.body_q[:g, :2]
        z = (c - plane) @ n_hat
        moved = (c - self.prev["q"]) @ t_hat
        interval = sim.time - self.prev["time"]
        dmg, rate = self.profiles.measure(z, self.grain_area, damage, moved, interval)
        self.writer.append_interface(sim.time, dmg, rate, self.run.axial_strain(),
                                     self.state["mean_slip"])  # fmt: skip
        self.prev = {"q": c.copy(), "time": sim.time}

    # -- checkpoints --------------------------------------------------------------------------
    def _checkpoint(self, position, status):
        """Flush the run file, then write the state that goes with it."""
        self._flush_all(status)
        state = simulation_state(self.sim)
        state["runner/upper_j"] = self.stations.upper_j
        state["runner/position"] = np.asarray(position, np.int64)
        for k in ("samples", "next_snapshot", "events", "slipping"):
            state[f"runner/{k}"] = self.state[k]
        state["runner/friction"] = self.state["friction"]
        state["runner/angle"] = self.state["angle"]
        state["runner/mean_slip"] = self.state["mean_slip"]
        state["runner/prev_q"] = self.prev["q"]
        state["runner/prev_time"] = self.prev["time"]
        for k, v in self.writer.rows.items():
            state[f"writer/{k}"] = v
        ref = self.run.reference
        state["runner/reference"] = np.nan if ref is None else ref
        start = getattr(self.run, "plate_start", None)
        state["runner/plate_start"] = np.nan if start is None else start
        attrs = {"model_hash": self.hash, "stage": self.run.stage, "status": status,
                 "labquake_version": __version__, "run_id": self.run_id,
                 "run_file": self.out_path.name,
                 "config_sha256": self.config_sha256}  # fmt: skip
        write_checkpoint(checkpoint_path(self.out_path), state, attrs)

    def _restore(self):
        path = checkpoint_path(self.out_path)
        if not path.exists():
            raise FileNotFoundError(
                f"no checkpoint {str(path)!r} beside {str(self.out_path)!r}: the run stopped "
                "before its first checkpoint (the first grain snapshot); run it again"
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
            raise ValueError(
                f"checkpoint {str(path)!r} belongs to another run ({owner!r}, run_id "
                f"{theirs or 'none'}; {self.out_path.name!r} has {run_id or 'none'}, or "
                "another scene): resuming from it would continue that run's state in this "
                f"file. This run's checkpoint is gone: simulate {self.out_path.name!r} again"
            )
        # (a run begun before run_ids: one now, written into its file below)
        self.run_id = run_id or uuid.uuid4().hex
        if attrs["model_hash"] != self.hash:
            raise ValueError(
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
                "'resumed_with_version')", UserWarning, stacklevel=3)  # fmt: skip
        restore_simulation(self.sim, state)
        self.run.stage = attrs["stage"]
        if "runner/plate_start" in state and hasattr(self.run, "plate_start"):
            start = float(state["runner/plate_start"])
            self.run.plate_start = None if np.isnan(start) else start
        ref = float(state["runner/reference"])
        self.run.reference = None if np.isnan(ref) else ref
        self.stations.upper_j[:] = state["runner/upper_j"]
        self.state["samples"] = int(state["runner/samples"])
        self.state["events"] = int(state["runner/events"])
        self.state["slipping"] = int(state["runner/slipping"])
        self.state["next_snapshot"] = float(state["runner/next_snapshot"])
        self.state["friction"] = float(state["runner/friction"])
        self.state["angle"] = float(state["runner/angle"])
        self.state["mean_slip"] = float(state["runner/mean_slip"])
        self.prev = {"q": np.array(state["runner/prev_q"]),
                     "time": float(state["runner/prev_time"])}  # fmt: skip
        self.position = tuple(int(v) for v in state["runner/position"])
        rows = {k: int(state[f"writer/{k}"]) for k in ("fault", "history", "grains",
                                                      "interface")}  # fmt: skip
        self.writer = RunWriter.reopen(self.out_path, self.history_vars, rows)
        if run_id is None:
            self.writer._file.attrs["run_id"] = self.run_id
        if resumed_with is not None:
            self.writer._file.attrs["resumed_with_version"] = resumed_with

    # -- the loop ---------------------------------------------------------------------------
    def _on_chunk(self, run_, stage, done, total, stop_at):
        """After every chunk of the stage driver (``every`` x ``hist_every`` steps, the
        stations sampled inside it): a history row, snapshots and checkpoints when due,
        progress, the stop."""
        sim, sp = self.sim, self.sampler
        if done == 0 and sim.steps > 0:
            return False  # a stage starts where the last one ended
        if sim.steps == 0 or (
            sim.steps % self.every != 0 and (done == total or stage.finished(self.run, done))
        ):
            sp.sample_now(self.model, sim.time)  # the first state; a stage's last, off-grid
        self._digest()
        self._record(stage)
        position = (self.stages.index(stage), done, total)
        if sim.time >= self.state["next_snapshot"] - 0.5 * sim.dt:
            self._snapshot()
            self.state["next_snapshot"] += self.snap_every
            self._checkpoint(position, "running")
        self._progress()
        if stop_at is not None and sim.time >= stop_at - 0.5 * sim.dt:
            self._checkpoint(position, "stopped")
            return True
        return False

    def _progress(self):
        """A tqdm bar on a terminal; elsewhere (a batch job, a notebook log) a line through
        ``logging`` every LOG_INTERVAL (30 s; ``$LABQUAKE_LOG_INTERVAL`` where set): simulated
        time, steps/s, events so far, projected end."""
        if not self.show_progress:
            return
        sim, now = self.sim, wallclock.perf_counter()
        end = self.scene.t_end
        if self.bar is not None:
            self.bar.n = round(sim.time / end * 1e6) / 1e6 * self.bar.total
            self.bar.set_postfix_str(f"t={sim.time * 1e6:.2f} us, events={self.state['events']}",
                                     refresh=False)  # fmt: skip
            self.bar.refresh()
            return
        if now - self._last_log < self._log_every or sim.steps == self._steps0:
            return  # (nothing to say before the first step: no rate yet)
        rate = (sim.time - self._t0_sim) / max(now - self._t0_wall, 1e-9)
        left = (end - sim.time) / rate if rate > 0 else float("inf")
        log.info("%s: t = %.4g of %.4g s, %d steps (%.0f steps/s), %d events, about %.0f s "
                 "left", self.scene.name, sim.time, end, sim.steps,
                 (sim.steps - self._steps0) / max(now - self._t0_wall, 1e-9),
                 self.state["events"], left)  # fmt: skip
        self._last_log = now

    def run_to(self, stop_at=None, progress=True) -> str:
        """Advance to the end (status ``complete``) or to ``stop_at`` [s] (``stopped``)."""
        t_wall = wallclock.perf_counter()
        self.show_progress = bool(progress)
        if self.show_progress:
            self._log_every = log_interval(self.LOG_INTERVAL)
        self._t0_wall = self._last_log = t_wall
        self._t0_sim, self._steps0 = self.sim.time, self.sim.steps
        if self.show_progress:  # the steps to go and their projected wall time, first
            sim, end = self.sim, self.scene.t_end
            say(projection(self.scene.name, max(end - sim.time, 0.0) / sim.dt,
                           self.model.n_grains, sim.dt, end, sim.time))  # fmt: skip
        if progress and sys.stderr.isatty():
            from tqdm import tqdm

            self.bar = tqdm(desc=self.scene.name, total=1.0,
                            bar_format="{l_bar}{bar}| {elapsed}<{remaining} {postfix}")  # fmt: skip
        try:
            stopped = run_stages(
                self.run, self.stages, self.every * self.hist_every,
                on_sample=lambda *a: self._on_chunk(*a, stop_at), start=self.position,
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
        if self.show_progress:
            log.info("%s: %d steps in %.1f s", self.scene.name, self.sim.steps,
                     wallclock.perf_counter() - t_wall)  # fmt: skip
        return "complete"

    def _warn_lost_contacts(self):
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


def run_fault(scene, out_path, progress: bool = True, stop_at=None) -> Path:
    """Run a sawcut scene and stream its run file; returns the path."""
    runner = FaultRunner(scene, out_path)
    runner.run_to(stop_at=stop_at, progress=progress)
    return runner.out_path


def check_stop_before_end(stop_at, t_end) -> None:
    """A stop at or after the scene's end would never happen: refused, not ignored."""
    if stop_at is not None and float(stop_at) >= float(t_end):
        raise ValueError(f"stop_at is {float(stop_at)!r} s, at or after the scene's t_end = "
                         f"{float(t_end)!r} s, where the run ends anyway; expected a stop "
                         "before t_end (or none)")  # fmt: skip


def resume_fault(out_path, stop_at=None, progress: bool = True) -> Path:
    """Continue a stopped, failed or killed fault run from its last checkpoint."""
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
        raise ValueError(f"{str(out_path)!r} has no 'config' attribute: not a fault run file")
    config = config.decode() if isinstance(config, bytes) else str(config)
    status = status.decode() if isinstance(status, bytes) else str(status)
    if status == "complete":
        raise ValueError(f"{str(out_path)!r} is a complete run: nothing to resume")
    scene = scene_from_toml(config, where=f"config of {str(out_path)!r}")
    check_stop_before_end(stop_at, scene.t_end)
    if stop_at is not None:
        path = checkpoint_path(out_path)
        if path.is_file():  # (none: FaultRunner says so)
            t = checkpoint_time(path)
            if float(stop_at) <= t:
                raise ValueError(
                    f"stop_at is {float(stop_at)!r} s, at or before the time of the "
                    f"checkpoint the run resumes from ({t!r} s, {str(path)!r}); expected a "
                    "stop after it (or none)"
                )
    runner = FaultRunner(scene, out_path, resume=True)
    runner.run_to(stop_at=stop_at, progress=progress)
    return out_path
