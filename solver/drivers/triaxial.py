"""A triaxial run: the calibration test through its stages, streamed to a run file.

:class:`TriaxialRunner` builds the :class:`~labquake.solver.experiments.triaxial.TriaxialRun`
of a triaxial scene and runs its isotropic and axial stages with the stage driver, as the
fault runs do (:mod:`labquake.solver.drivers._runner`): a ``history`` row every
``history_interval`` (σ1, σ3, the strains, the apparent friction of Eqs. 1-3 at 60°, the
energy budget), written a block of rows at a time, and ``n_snapshots`` grain snapshots
(centroids, relative damage, polygon vertices) over the axial stage, the first at its
start.  The run file holds no fault (no root ``time`` or ``x``).

A checkpoint follows every snapshot but the last (the run ends there); through the
isotropic stage one comes every ``isotropic_duration / max(n_snapshots, 2)`` (fewer where
the stage comes to rest sooner); one is written at ``stop_at``.  A run stopped, failed or
killed after its first checkpoint resumes from its last with the bits of an uninterrupted
run.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from ..experiments._common import FAULT_ANGLE_DEG, friction_apparent
from ..experiments.triaxial import TriaxialRun, grain_damage
from ..integration.stages import Loading
from ..output.checkpoint import model_hash
from ..output.datasets import DERIVED_VARIABLES, HISTORY_VARIABLES
from ..output.writer import RunWriter
from ..scenes import scene_to_toml
from ._runner import StreamedRunner, sha256

__all__ = ["TriaxialRunner", "run_triaxial"]

ENERGIES = ("kinetic_energy", "strain_energy", "membrane_strain_energy", "damping_work",
            "damage_work", "friction_work", "membrane_friction_work", "pressure_work",
            "external_work")  # fmt: skip


class TriaxialRunner(StreamedRunner):
    """A triaxial scene built, its run file open; :meth:`run_to` advances it (to the end
    or to ``stop_at``)."""

    # the triaxial test has no fault; σ1 = σ3 = 0 gives no apparent friction
    MAY_BE_NAN = ("friction_fault", "friction_apparent")

    def __init__(self, scene, out_path, resume: bool = False):
        if getattr(scene, "kind", None) != "triaxial":
            raise ValueError(f"scene kind {getattr(scene, 'kind', None)!r}: the triaxial "
                             "runner runs scenes of kind 'triaxial'")  # fmt: skip
        self.scene = scene
        self.out_path = Path(out_path)
        self.run = run = TriaxialRun(scene)
        self.sim = run.sim
        m = self.model = run.model
        self.stages = run.stages()
        self.interval = max(1, round(scene.history_interval / scene.time_step))
        self.history_vars = {**HISTORY_VARIABLES, **DERIVED_VARIABLES}
        self.hash = model_hash(m)
        self.config_sha256 = sha256(scene_to_toml(scene))  # (the checkpoints carry it)
        g = m.n_grains
        # each grain's polygon vertices, grain by grain (CSR offsets)
        grain_verts = np.flatnonzero(m.vert_body < g)
        self.vertex_order = grain_verts[np.argsort(m.vert_body[grain_verts], kind="stable")]
        counts = np.bincount(m.vert_body[grain_verts], minlength=g)
        self.vertex_ptr = np.concatenate([[0], np.cumsum(counts)])
        self.grain_area = m.body_mass[:g] / scene.density
        self._cache = {}  # the checkpoint and snapshot steps of each stage (by its index)
        self._done = 0  # steps of the current stage at the last call of _on_chunk
        self._open(resume)
        if resume:
            self._done = self.position[1]

    def _attrs(self):
        s = self.scene
        return {
            **self._common_attrs(),
            "sigma3": s.sigma3,
            "fault_angle_deg": FAULT_ANGLE_DEG,  # of the history's friction_apparent
            "confinement": s.confinement,
        }

    def _first_checkpoint(self):
        n = max(self.scene.n_snapshots, 2)
        return (f"{self.scene.isotropic_duration / n:.3g} s into the isotropic stage, "
                "isotropic_duration / n_snapshots, or the axial stage's start if sooner")

    def _new_writer(self, attrs):
        return RunWriter(self.out_path, None, attrs, self.history_vars,
                         n_grains=self.model.n_grains, grain_area=self.grain_area,
                         grain_vertex_ptr=self.vertex_ptr)  # fmt: skip

    # -- rows and snapshots ---------------------------------------------------------------
    def _history_row(self, stage):
        run, sim = self.run, self.sim
        e = sim.energies()
        eps1, eps_v = run.strains()
        s1, s3 = run.sigma1(), run.scene.sigma3
        with np.errstate(invalid="ignore", divide="ignore"):
            mu = float(friction_apparent(s1, s3))
        return {
            "time": sim.time, "sigma1": s1, "sigma3": s3, "axial_strain": eps1,
            "volumetric_strain": eps_v, "differential_stress": s1 - s3,
            **{k: e[k] for k in ENERGIES}, "energy_residual": e["residual"],
            "stage": 0.0 if run.stage == "isotropic" else 1.0,
            "broken_fraction": sim.broken_fraction(),
            "friction_apparent": mu, "friction_fault": np.nan,
        }  # fmt: skip

    def _snapshot(self):
        m, sim = self.model, self.sim
        g = m.n_grains
        damage = grain_damage(m, sim.bond_damage(), sim.node_bonded)
        verts = m.vertex_positions()[self.vertex_order]
        self.writer.append_grains(sim.time, m.body_q[:g, 0], m.body_q[:g, 1], damage, verts)

    # -- checkpoints ----------------------------------------------------------------------
    def _runner_state(self):
        ref = self.run.reference
        return {"reference": np.full(2, np.nan) if ref is None else np.asarray(ref, float)}

    def _restore_runner(self, state):
        ref = np.asarray(state["runner/reference"], float)
        self.run.reference = None if np.isnan(ref).any() else (float(ref[0]), float(ref[1]))

    # -- the loop -------------------------------------------------------------------------
    def _marks(self, stage, total):
        """(checkpoints, snapshots): the steps of ``stage`` after which a checkpoint is due
        (multiples of the isotropic stage's longest length over ``max(n_snapshots, 2)``,
        each at the first chunk that reaches it) and those at which the axial stage's
        chunks end for a snapshot (``max(n_snapshots, 2)``, the first at its start)."""
        key = (self.stages.index(stage), total)
        if key not in self._cache:
            n = max(self.scene.n_snapshots, 2)
            if isinstance(stage, Loading):
                snaps = np.linspace(0, total, n).round().astype(int)[1:]
                self._cache[key] = ([], sorted(set(snaps.tolist())))
            else:
                ticks = np.linspace(0, total, n + 1).round().astype(int)[1:-1]
                self._cache[key] = (sorted(set(ticks.tolist())), [])
        return self._cache[key]

    def _stops(self, run_, stage, total):
        return self._marks(stage, total)[1]

    def _on_chunk(self, run_, stage, done, total, stop_at):
        """After every chunk of the stage driver (``history_interval``, cut at the axial
        stage's snapshots): a history row, snapshots and checkpoints when due, progress,
        the stop."""
        before, self._done = self._done, done
        position = (self.stages.index(stage), done, total)
        ticks, snaps = self._marks(stage, total)
        if isinstance(stage, Loading):
            if done == 0:  # the reference state of the axial stage: its first snapshot
                self._snapshot()
                self._checkpoint(position, "running")
                return False
            self._record(stage)
            if done in snaps:
                self._snapshot()
                if done < total:  # (the run ends at its last)
                    self._checkpoint(position, "running")
        else:
            if done == 0 and self.sim.steps > 0:
                return False  # (a stage starts where the last one ended)
            self._record(stage)
            if any(before < t <= done for t in ticks):
                self._checkpoint(position, "running")
        self._progress(stage)
        return self._stop_here(position, stop_at)


def run_triaxial(scene, progress: bool = True):
    """Run a triaxial scene; returns ``(run, history, snapshots)`` in memory.

    The run streams through a :class:`TriaxialRunner` to a run file in a temporary folder,
    which is read back and deleted: ``history`` maps ``time`` and each history variable to
    an array, ``snapshots`` maps ``time``, ``x``, ``y`` and ``damage`` to arrays of shape
    (snapshot[, grain]).  For short runs (tests, notebooks); :func:`~labquake.solver.
    drivers.simulate.simulate` writes the run file where it is wanted, checkpointed."""
    import h5py

    with tempfile.TemporaryDirectory(prefix="labquake-triaxial-") as folder:
        runner = TriaxialRunner(scene, Path(folder) / "run.nc")
        runner.run_to(progress=progress)
        with h5py.File(runner.out_path, "r") as f:
            h, g = f["history"], f["grains"]
            history = {k: np.array(h[k]) for k in ("time", *runner.history_vars)}
            snaps = {"time": np.array(g["snapshot_time"]),
                     **{k: np.array(g[k]) for k in ("x", "y", "damage")}}  # fmt: skip
    return runner.run, history, snaps
