"""``simulate(scene, out_path)``: run a scene and write its run file."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from .output import HISTORY_VARIABLES, grains_dataset, history_dataset, write_triaxial_run
from .scenes import Scene, load_scene
from .triaxial import TriaxialRun, grain_damage

__all__ = ["run_triaxial", "simulate"]


def _record(run: TriaxialRun, records):
    sim = run.sim
    e = sim.energies()
    eps1, eps_v = run.strains()
    s1 = run.sigma1()
    c = sim.contacts
    bonded = c.bonded[: c.n] == 1
    values = {
        "time": sim.time,
        "sigma1": s1,
        "sigma3": run.scene.sigma3,
        "axial_strain": eps1,
        "volumetric_strain": eps_v,
        "differential_stress": s1 - run.scene.sigma3,
        "energy_residual": e["residual"],
        "stage": 0.0 if run.stage == "isotropic" else 1.0,
        "broken_fraction": float(np.mean(c.damage[: c.n][bonded] >= 1.0)) if bonded.any() else 0.0,
    }
    for key in ("kinetic_energy", "strain_energy", "membrane_strain_energy", "damping_work",
                "damage_work", "friction_work", "membrane_friction_work", "pressure_work",
                "external_work"):  # fmt: skip
        values[key] = e[key]
    if not all(np.isfinite(v) for v in values.values()):
        raise RuntimeError(f"non-finite state at t = {sim.time:.6g} s: {values}")
    for key, v in values.items():
        records[key].append(v)


def run_triaxial(scene: Scene, progress: bool = True):
    """Run the two stages; returns ``(run, history_records, snapshots)``."""
    run = TriaxialRun(scene)
    sim = run.sim
    n_chunk = max(1, round(scene.history_interval / scene.time_step))
    records = {k: [] for k in ("time", *HISTORY_VARIABLES)}
    snaps = {"time": [], "x": [], "y": [], "damage": []}
    g = run.model.n_grains

    def snapshot():
        snaps["time"].append(sim.time)
        snaps["x"].append(run.model.body_q[:g, 0].copy())
        snaps["y"].append(run.model.body_q[:g, 1].copy())
        snaps["damage"].append(grain_damage(run.model, sim.contacts))

    _record(run, records)
    n_iso = round(scene.isotropic_duration / scene.time_step)
    done = 0
    while done < n_iso:
        run.advance(min(n_chunk, n_iso - done))
        done += n_chunk
        _record(run, records)
        if run.isotropic_converged() and done >= n_iso // 4:
            break
    run.start_axial()
    snapshot()
    n_axial = round(
        scene.axial_strain_max * run.reference[0] / (scene.plate_velocity * scene.time_step)
    )
    snap_at = set(np.linspace(0, n_axial, max(scene.n_snapshots, 2)).round().astype(int)[1:])
    bar = None
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(
            total=n_axial, desc=f"{scene.name} sigma3={scene.sigma3 / 1e6:g} MPa", unit="step"
        )
    done = 0
    while done < n_axial:
        n = min(n_chunk, n_axial - done)
        nxt = min((s for s in snap_at if s > done), default=n_axial)
        n = min(n, nxt - done)
        run.advance(n)
        done += n
        _record(run, records)
        if done in snap_at:
            snapshot()
        if bar is not None:
            bar.update(n)
    if bar is not None:
        bar.close()
    return run, records, snaps


def simulate(scene, out_path, progress: bool = True) -> Path:
    """Run a scene and write its run file.

    Parameters
    ----------
    scene : Scene or str
        A :class:`Scene` or a name/path for :func:`load_scene`.
    out_path : str or os.PathLike
        Run file to write (netCDF-4, groups ``history`` and ``grains``).
    progress : bool
        Progress bar on a terminal.

    Returns
    -------
    pathlib.Path
        ``out_path``.
    """
    if not isinstance(scene, Scene):
        scene = load_scene(scene)
    out_path = Path(out_path)
    run, records, snaps = run_triaxial(scene, progress=progress)
    grain_area = run.model.body_mass[: run.model.n_grains] / scene.density
    history = history_dataset(records)
    grains = grains_dataset(snaps["time"], snaps["x"], snaps["y"], snaps["damage"], grain_area)
    write_triaxial_run(out_path, scene, run.model.n_grains, history, grains)
    return out_path
