"""A fault run: a sawcut scene through its stages, streamed to a run file.

``run_fault(scene, out_path)`` builds the :class:`~labquake.solver.sawcut.SawcutRun`, puts
fault stations on the lower frontier (:mod:`labquake.solver.output.stations`), runs the
isotropic and loading stages with the stage driver and streams the fault kinematics (every
``output_interval``), the history (every ``history_interval``) and grain snapshots to the
run file through :class:`~labquake.solver.output.writer.RunWriter`, buffering one block of
rows at a time, so memory does not grow with the run.  The history holds σ1 (the upper
plate's force over the sample width), σ3, the axial strain of the sample, the apparent
friction (Eqs. 1-3 at θ = 60°), the fault friction (Eq. 6 from the stations), the
monitored fault angle and the energy budget.
"""

from __future__ import annotations

import logging
import sys
import time as wallclock

import numpy as np

from labquake import __version__

from . import _dynamics_kernels as K
from .output.datasets import SHEAR_MODULUS_MARBLE, friction_apparent
from .output.stations import build_stations, sample_stations
from .output.writer import RunWriter
from .sawcut import SawcutRun
from .scenes import scene_to_toml
from .stages import Confinement, Loading, run_stages
from .triaxial import grain_damage

__all__ = ["FAULT_HISTORY", "run_fault"]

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


def _plate_force(run) -> float:
    """Vertical force of the upper block on the upper plate [N/m] (> 0 in compression)."""
    pts = run.plates["upper"]
    f = run.sim.point_fcat[pts][:, [K.CAT_FEM, K.CAT_VISCOUS, K.CAT_ABSORB, K.CAT_CONTACT], 1]
    return float(f.sum())


def run_fault(scene, out_path, progress: bool = True):
    """Run a sawcut scene and stream its run file; returns the path."""
    t_wall = wallclock.perf_counter()
    spec = scene.spec()
    run = SawcutRun(spec, time_step=None)
    sim = run.sim
    bound = sim.dt / 0.8
    if scene.time_step <= 0.8 * bound:
        sim.dt = scene.time_step
    else:
        log.warning("time_step %.3g s is above 0.8 x the stable bound %.3g s; using %.3g s",
                    scene.time_step, bound, sim.dt)  # fmt: skip
    dt = sim.dt
    every = max(1, round((scene.output_interval or 100 * dt) / dt))
    hist_every = max(1, round((scene.history_interval or 10 * every * dt) / (every * dt)))
    snap_every = scene.snapshot_interval or scene.t_end / 20
    g = run.geometry
    stations = build_stations(
        run.model,
        run.lower,
        run.upper,
        g["origin"],
        spec.fault_angle_deg,
        scene.station_spacing or spec.grain_size,
    )
    n = stations.n
    m = run.model
    attrs = {
        "schema_version": "1",
        "source": "labquake.solver",
        "shear_modulus": SHEAR_MODULUS_MARBLE,
        "out_of_plane_width": 1.0,
        "density": scene.density,
        "scene": scene.name,
        "config": scene_to_toml(scene),
        "seed": int(scene.seed),
        "sigma3": scene.sigma3,
        "fault_angle_deg": scene.fault_angle_deg,
        "fault_length": float(g["fault_length"]),
        "loading_velocity": scene.plate_velocity,
        "time_step": dt,
        "time_step_requested": scene.time_step,
        "n_grains": int(m.n_grains),
        "labquake_version": __version__,
    }
    writer = RunWriter(out_path, stations.x, attrs, FAULT_HISTORY, n_grains=m.n_grains,
                       grain_area=m.body_mass[: m.n_grains] / scene.density)  # fmt: skip
    block = 256
    buf = {k: np.zeros((block, n)) for k in ("slip_rate", "slip", "shear_stress",
                                            "normal_stress")}  # fmt: skip
    buf_t = np.zeros(block)
    hist_rows = {k: [] for k in ("time", *FAULT_HISTORY)}
    state = {"rows": 0, "samples": 0, "next_snapshot": 0.0, "friction": np.nan, "angle": 60.0,
             "bar": None}  # fmt: skip

    def sample():
        k = state["rows"]
        out = [buf[v][k] for v in ("slip_rate", "slip", "normal_stress", "shear_stress")]
        theta, mu = sample_stations(
            m.point_q, m.point_v, stations.ref_q, stations.origin, stations.lower_a,
            stations.lower_b, stations.lower_xi, stations.lower_chain, stations.upper_chain,
            stations.upper_j, stations.adj_ptr, stations.adj_tri, stations.adj_w,
            stations.weights, m.tri, m.tri_dndx, m.tri_lam, m.tri_mu, m.corotational, *out,
        )  # fmt: skip
        buf_t[k] = sim.time
        state["rows"] = k + 1
        state["friction"], state["angle"] = mu, np.degrees(theta)
        if state["rows"] == block:
            flush_fault()

    def flush_fault():
        k = state["rows"]
        writer.append_fault(buf_t[:k], {v: buf[v][:k] for v in buf})
        state["rows"] = 0

    def record(stage):
        e = sim.energies()
        s1 = _plate_force(run) / spec.width
        values = {
            "time": sim.time, "sigma1": s1, "sigma3": spec.sigma3,
            "axial_strain": run.axial_strain(),
            "friction_apparent": float(friction_apparent(s1, spec.sigma3)),
            "friction_fault": state["friction"], "fault_angle": state["angle"],
            "kinetic_energy": e["kinetic_energy"], "strain_energy": e["strain_energy"],
            "damping_work": e["damping_work"], "damage_work": e["damage_work"],
            "friction_work": e["friction_work"], "radiated_work": e["absorbed_work"],
            "external_work": e["external_work"], "energy_residual": e["residual"],
            "broken_fraction": sim.broken_fraction(),
            "stage": 0.0 if isinstance(stage, Confinement) else 1.0,
        }  # fmt: skip
        if not all(np.isfinite(v) for k, v in values.items() if k != "friction_fault"):
            bad = [k for k, v in values.items() if not np.isfinite(v)]
            raise RuntimeError(
                f"non-finite {bad} at t = {sim.time:.6g} s (step {sim.steps}): the run "
                "blew up (time step too large for the contacts, or a lost body)"
            )
        for key, v in values.items():
            hist_rows[key].append(v)

    def flush_all(status):
        flush_fault()
        if hist_rows["time"]:
            writer.append_history(hist_rows["time"], hist_rows)
            for v in hist_rows.values():
                v.clear()
        writer.flush(status)

    def snapshot():
        writer.append_grains(sim.time, m.body_q[: m.n_grains, 0], m.body_q[: m.n_grains, 1],
                             grain_damage(m, sim.bond_damage(), sim.node_bonded))  # fmt: skip

    def on_sample(run_, stage, done, total):
        if done == 0 and sim.steps > 0:
            return  # a stage starts where the last one's sample was taken
        sample()
        state["samples"] += 1
        if state["samples"] % hist_every == 1 or hist_every == 1:
            record(stage)
        if sim.time >= state["next_snapshot"] - 0.5 * dt:
            snapshot()
            state["next_snapshot"] += snap_every
            flush_all("running")
        if state["bar"] is not None and isinstance(stage, Loading):
            state["bar"].n = done
            state["bar"].refresh()

    stages = [
        Confinement(
            max_duration=scene.isotropic_duration,
            tolerance=scene.isotropic_tolerance,
            rest_speed=1e-3 * spec.plate_velocity,
            damping=scene.isotropic_damping or run.default_isotropic_damping(),
        ),
        Loading(t_end=scene.t_end, velocity=spec.plate_velocity),
    ]
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        state["bar"] = tqdm(desc=f"{scene.name}", unit="step")
    try:
        run_stages(run, stages, every, on_sample=on_sample)
    except BaseException as exc:
        flush_all(f"failed: {type(exc).__name__}: {exc}")
        writer.close(f"failed: {type(exc).__name__}: {exc}")
        raise
    finally:
        if state["bar"] is not None:
            state["bar"].close()
    flush_all("complete")
    writer.close("complete")
    log.info("%s: %d steps in %.1f s", scene.name, sim.steps, wallclock.perf_counter() - t_wall)
    return writer.path
