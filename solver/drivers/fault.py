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

import logging
import math
from pathlib import Path

import numpy as np

from ..experiments import FAULT_KINDS, RUNS
from ..experiments._common import grain_damage
from ..integration.stages import Confinement, Loading
from ..output.checkpoint import model_hash
from ..output.profiles import FaultProfiles
from ..output.stations import StationSampler, build_stations
from ..output.writer import RunWriter
from ..scenes import scene_to_toml
from ._runner import StreamedRunner, checkpoint_path, resume_run, sha256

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


class FaultRunner(StreamedRunner):
    """A sawcut scene built, its stations placed, its run file open; :meth:`run_to`
    advances it (to the end or to ``stop_at``)."""

    BLOCK = 256  # fault rows buffered between appends
    # the fault friction is NaN before the first station sample; the apparent friction
    # where σ1 and σ3 give no normal stress
    MAY_BE_NAN = ("friction_fault", "friction_apparent")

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
        self.config_sha256 = sha256(scene_to_toml(scene))  # (the checkpoints carry it)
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
        self.interval = self.every * self.hist_every  # (steps between two history rows)
        self._open(resume)

    def _new_writer(self, attrs):
        # (uncompressed, the writer's default: kill-safe up to the last flush, RunWriter)
        m = self.model
        return RunWriter(
            self.out_path, self.stations.x, attrs, self.history_vars,
            n_grains=m.n_grains, grain_area=self.grain_area, z=self.profiles.z,
            grain_vertex_ptr=self.vertex_ptr,
        )  # fmt: skip

    def _attrs(self):
        s, g = self.scene, self.run.geometry
        return {
            **self._common_attrs(),
            "youngs_modulus": s.youngs_modulus,
            "poisson_ratio": s.poisson_ratio,
            **wave_speeds(s.youngs_modulus, s.poisson_ratio, s.density),
            **(
                {"normal_stress_applied": s.normal_stress}
                if s.kind == "shear"
                else {"sigma3": s.sigma3}
            ),
            "fault_angle_deg": s.fault_angle_deg,
            "fault_length": float(g["fault_length"]),
            "time_step_requested": s.time_step,
            # the loading blocks' material (the shear scene's blocks share the sample's ν)
            "block_youngs_modulus": float(self.run.block_material.youngs_modulus),
            "block_poisson_ratio": float(self.run.block_material.poisson_ratio),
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

    _flush_rows = _flush_fault

    def _history_row(self, stage):
        sim, run = self.sim, self.run
        e = sim.energies()
        return {
            "time": sim.time, **run.loading_history(),
            "friction_fault": self.state["friction"], "fault_angle": self.state["angle"],
            "kinetic_energy": e["kinetic_energy"], "strain_energy": e["strain_energy"],
            "damping_work": e["damping_work"], "damage_work": e["damage_work"],
            "friction_work": e["friction_work"], "radiated_work": e["absorbed_work"],
            "external_work": e["external_work"], "energy_residual": e["residual"],
            "broken_fraction": sim.broken_fraction(),
            "stage": 0.0 if isinstance(stage, Confinement) else 1.0,
        }  # fmt: skip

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
    def _runner_state(self):
        state = {"upper_j": self.stations.upper_j}
        for k in ("samples", "next_snapshot", "events", "slipping", "friction", "angle",
                  "mean_slip"):  # fmt: skip
            state[k] = self.state[k]
        state["prev_q"] = self.prev["q"]
        state["prev_time"] = self.prev["time"]
        ref = self.run.reference
        state["reference"] = np.nan if ref is None else ref
        start = getattr(self.run, "plate_start", None)
        state["plate_start"] = np.nan if start is None else start
        return state

    def _restore_runner(self, state):
        if "runner/plate_start" in state and hasattr(self.run, "plate_start"):
            start = float(state["runner/plate_start"])
            self.run.plate_start = None if np.isnan(start) else start
        ref = float(state["runner/reference"])
        self.run.reference = None if np.isnan(ref) else ref
        self.stations.upper_j[:] = state["runner/upper_j"]
        for k in ("samples", "events", "slipping"):
            self.state[k] = int(state[f"runner/{k}"])
        for k in ("next_snapshot", "friction", "angle", "mean_slip"):
            self.state[k] = float(state[f"runner/{k}"])
        self.prev = {"q": np.array(state["runner/prev_q"]),
                     "time": float(state["runner/prev_time"])}  # fmt: skip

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
        self._progress(stage)
        return self._stop_here(position, stop_at)

    def _progress_note(self):
        return f"{self.state['events']} events"


def run_fault(scene, out_path, progress: bool = True, stop_at=None) -> Path:
    """Run a sawcut scene and stream its run file; returns the path."""
    runner = FaultRunner(scene, out_path)
    runner.run_to(stop_at=stop_at, progress=progress)
    return runner.out_path


def resume_fault(out_path, stop_at=None, progress: bool = True) -> Path:
    """Continue a stopped, failed or killed fault run from its last checkpoint."""
    return resume_run(out_path, lambda scene: FaultRunner, stop_at=stop_at, progress=progress)
