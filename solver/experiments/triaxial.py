"""The triaxial calibration test (Section II, Figures 1-3 of the seed paper).

A rectangle of bonded polygonal grains between a fixed bottom plate and a top plate.
Stage 1 (isotropic): the confining stress σ3 acts on the lateral sides and on the top
plate, which is free in y; global damping brings the sample to rest.  Stage 2 (axial): the
top plate moves down at constant velocity, the lateral confinement stays.  Measured: σ1
from the plate forces, ε1 from the plate gap, ε_V from the area enclosed by the plates and
the lateral boundary, grain relative damage.

Two confinements (scene key ``confinement``):

* ``"membrane"`` (the paper's): σ3 is a follower pressure on the outer face of an elastic
  membrane on each side (:mod:`labquake.solver.loading.membrane`), attached to the plates and in
  frictional contact with the grains; ε_V uses the area inside the membranes.
* ``"pressure"``: σ3 is a follower pressure on the grain edges that formed the lateral
  sides at the start (each grain keeps its kinematic freedom); ε_V uses the area inside
  the chains of their vertices.

docs/solver.md compares the two.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..grains.tessellation import generate_tessellation
from ..integration.dynamics import Simulation
from ..integration.stages import Confinement, Loading
from ..loading.membrane import add_membranes
from ..model import build_model
from ._common import grain_damage
from ._registry import register_run

if TYPE_CHECKING:  # the scene layer sits above the experiments; only its type is named
    from ..scenes import Scene

__all__ = ["TriaxialRun", "grain_damage"]


def _skin(model, width, height, tol):
    """Grain segments on the left/right sides and the vertex chains that follow them."""
    v = model.vertex_positions()
    a, b = model.seg_a, model.seg_b
    grain = model.seg_body < model.n_grains
    left = grain & (np.abs(v[a, 0]) < tol) & (np.abs(v[b, 0]) < tol)
    right = grain & (np.abs(v[a, 0] - width) < tol) & (np.abs(v[b, 0] - width) < tol)
    segs = np.flatnonzero(left | right)
    # the enclosed area: left chain bottom -> top is reversed, right chain bottom -> top
    chains = []
    for side in (left, right):
        s = np.flatnonzero(side)
        ends = np.concatenate([a[s], b[s]])
        y0 = v[ends, 1]
        chains.append(ends[np.argsort(y0, kind="stable")])
    return segs, chains[0], chains[1]


@register_run("triaxial")
class TriaxialRun:
    """Builds and advances the triaxial test of a :class:`Scene`.

    Attributes
    ----------
    sim : Simulation
    stage : str
        ``"isotropic"`` or ``"axial"``.
    """

    def __init__(self, scene: Scene):
        self.scene = scene
        tess = generate_tessellation(
            scene.width, scene.height, scene.grain_size, scene.seed,
            lloyd_iterations=scene.lloyd_iterations,
        )  # fmt: skip
        model = build_model(tess, scene.density)
        g = model.n_grains
        self.bottom, self.top = g, g + 1
        tol = 1e-9 * scene.grain_size
        self.skin_segments, self.left_chain, self.right_chain = _skin(
            model, scene.width, scene.height, tol
        )
        # the grain skin's vertex chains, whatever the confinement (for comparisons)
        self.skin_chains = (self.left_chain, self.right_chain)
        self.membranes = None
        if scene.confinement == "membrane":
            model, self.membranes = add_membranes(
                model, scene.width, scene.height, bottom=self.bottom, top=self.top,
                segment_length=scene.grain_size / scene.membrane_resolution,
                thickness=scene.membrane_thickness, modulus=scene.membrane_modulus,
                density=scene.membrane_density,
            )  # fmt: skip
            self.left_chain = self.membranes.left_chain
            self.right_chain = self.membranes.right_chain
        self.model = model
        # the top plate is free in y during the isotropic stage; its mass is that of two
        # rows of grains, so that it does not set the time step
        self.plate_mass = scene.density * scene.width * 2 * scene.grain_size
        model.body_invm[self.top, 1] = 1.0 / self.plate_mass
        self.sim = Simulation(
            model, scene.czm, scene.time_step, czm_weighting=scene.czm_weighting,
            wall_friction=scene.plate_friction,
            membrane_stiffness=scene.membrane_penalty * scene.k,
            membrane_friction=scene.membrane_friction, global_damping=scene.isotropic_damping,
        )  # fmt: skip
        # the outer face of the top plate (its top segment) carries the axial confinement
        vtop = model.vertex_positions()
        top_segs = np.flatnonzero(model.seg_body == self.top)
        ya = vtop[model.seg_a[top_segs], 1]
        yb = vtop[model.seg_b[top_segs], 1]
        self.top_face = int(top_segs[np.argmax(np.minimum(ya, yb))])
        self.face_length = float(
            np.hypot(*(vtop[model.seg_a[self.top_face]] - vtop[model.seg_b[self.top_face]]))
        )
        plate_y = vtop[model.vert_body == self.top, 1]
        self.plate_half = float(model.body_q[self.top, 1] - plate_y.min())
        self.stage = "isotropic"
        self.reference = None  # (height, area) at the start of axial loading
        self._apply_pressure()

    # -- measurements ---------------------------------------------------------------------
    def plate_gap(self) -> float:
        q = self.model.body_q
        return float(q[self.top, 1] - q[self.bottom, 1] - 2 * self.plate_half)

    def enclosed_area(self, chains=None) -> float:
        """Area bounded by the lateral boundary and the plates' inner faces [m^2].

        ``chains`` = (left, right) vertex chains from bottom to top; default the boundary
        of the confinement (membranes or grain skin), ``self.skin_chains`` the grain skin.
        """
        v = self.sim.vert_pos
        q = self.model.body_q
        y_bot = q[self.bottom, 1] + self.plate_half
        y_top = q[self.top, 1] - self.plate_half
        left_chain, right_chain = (self.left_chain, self.right_chain) if chains is None else chains
        left = v[left_chain]
        right = v[right_chain]
        poly = np.vstack([
            [[right[0, 0], y_bot]], right, [[right[-1, 0], y_top]],
            [[left[-1, 0], y_top]], left[::-1], [[left[0, 0], y_bot]],
        ])  # fmt: skip
        x, y = poly[:, 0], poly[:, 1]
        return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))

    def sample_width(self) -> float:
        return self.enclosed_area() / self.plate_gap()

    def sigma1(self) -> float:
        """Axial stress from the grain forces on the two plates (compression > 0) [Pa]."""
        f = self.sim.body_fcat
        f_top = f[self.top, 0, 1] + f[self.top, 1, 1]
        f_bot = f[self.bottom, 0, 1] + f[self.bottom, 1, 1]
        return float(0.5 * (f_top - f_bot) / self.sample_width())

    def strains(self):
        """Axial strain (shortening > 0) and volumetric strain (dilatancy > 0) from the
        start of axial loading (zero during the isotropic stage)."""
        if self.reference is None:
            return 0.0, 0.0
        h0, a0 = self.reference
        return (h0 - self.plate_gap()) / h0, (self.enclosed_area() - a0) / a0

    # -- loading ---------------------------------------------------------------------------
    def _apply_pressure(self):
        s = self.scene
        if self.membranes is None:
            segs = self.skin_segments
            p = np.full(segs.size, s.sigma3)
        else:
            # the membranes' outer face is on the left of their segments
            segs = self.membranes.segments
            p = np.full(segs.size, -s.sigma3)
        if self.stage == "isotropic":
            segs = np.append(segs, self.top_face)
            p = np.append(p, s.sigma3 * self.sample_width() / self.face_length)
        self.sim.set_pressure(segs, p)

    def start_axial(self):
        """Switch the top plate to constant velocity and take the strain reference."""
        m = self.model
        m.body_invm[self.top, 1] = 0.0
        m.body_v[self.top] = [0.0, -self.scene.plate_velocity, 0.0]
        self.sim.global_damping = self.scene.axial_damping
        self.stage = "axial"
        self.reference = (self.plate_gap(), self.enclosed_area())
        self._apply_pressure()
        self.sim.check_time_step(self.sim.dt)

    # -- the stage driver's interface (labquake.solver.integration.stages) ---------
    def stages(self):
        """Stage 1 (isotropic, at most ``isotropic_duration``, at least a quarter of it),
        then axial loading to ``axial_strain_max``."""
        s = self.scene
        n_iso = round(s.isotropic_duration / s.time_step)
        return [
            Confinement(
                max_duration=s.isotropic_duration,
                min_duration=(n_iso // 4) * s.time_step,
                tolerance=s.isotropic_tolerance,
                rest_speed=1e-3 * max(s.plate_velocity, 1e-9),
                damping=s.isotropic_damping,
            ),
            Loading(
                axial_strain=s.axial_strain_max,
                t_end=s.t_end,
                velocity=s.plate_velocity,
                damping=s.axial_damping,
            ),
        ]

    def begin(self, stage):
        if isinstance(stage, Loading):
            self.start_axial()
        else:
            self.sim.global_damping = stage.damping

    def confinement_error(self) -> float:
        s3 = self.scene.sigma3
        return 0.0 if s3 == 0 else abs(self.sigma1() - s3) / s3

    def plate_speed(self) -> float:
        # without confinement there is nothing to wait for
        return 0.0 if self.scene.sigma3 == 0 else abs(float(self.model.body_v[self.top, 1]))

    def axial_strain(self) -> float:
        return self.strains()[0]

    def reference_height(self) -> float:
        return self.reference[0]

    def advance(self, n_steps: int):
        if self.stage == "isotropic":
            self._apply_pressure()  # the top face load follows the current sample width
        self.sim.run(n_steps)

    def isotropic_converged(self) -> bool:
        stage = self.stages()[0]
        return (self.confinement_error() < stage.tolerance
                and self.plate_speed() < stage.rest_speed)  # fmt: skip
