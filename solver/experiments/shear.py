r"""Periodic direct shear: a horizontal fault, periodic along it, between two bonded grain
layers on elastic blocks, under constant normal stress, driven at constant velocity.

The minimal scene for long event catalogues (no fault ends, no sample geometry to wear
out): the sawcut's physics (the same grains, cohesive law, contacts, continuum and
loading system) on a fault of length L that repeats along x.

Geometry (fault plane y = 0, period L along x)::

        upper plate  (rigid: pressure σn in y, velocity -V in x)
        upper loading block   H_b  (compliant, absorbing layer next to the plate)
        upper sample          H_s  (marble)
        upper grain layer     T    (rough surface of whole grain edges, facing down)
    ----------------------------------------------------------------- fault, y = 0
        lower grain layer     T
        lower sample          H_s
        lower loading block   H_b
        lower plate  (fixed)

Each half is one periodic continuum mesh (linear triangles, fine along the grain layer
and graded away from it) with two materials: the sample's marble next to the layer and,
beyond ``sample_thickness``, the loading block, whose shear modulus gives the loading
system its stiffness per fault area, :math:`k = G_b / (2 H_b)` [Pa/m] (``shear_stiffness``;
the two blocks in series; the marble adds :math:`G / (2 H_s)` in series).  Its Poisson
ratio is the sample's.  The layers are tessellated periodically
(:func:`~labquake.solver.grains.tessellation.generate_tessellation`) and bonded to their
continua like the sawcut's; the continua close on themselves through periodic point pairs
(the right side's nodes move as rigid pairs with the left side's); contacts pair every
node with the nearest image of its partner (``Model.period``).

The normal stress is servo-controlled (as in a biaxial press): the upper plate's normal
velocity is set, inside the time loop every twentieth of ``servo_time``, from the error
between σn and the plate's normal reaction (capped at ``servo_speed``).  Stage 1 (normal
loading): the plate, free along x (a rigid body) and servo-controlled in y, closes the
halves under global damping until it rests, carries σn and no shear: the rough surfaces
settle where the fault carries none (held in x instead, the closing left a shear of 2 %
of σn on a 0.3 mm fault of 10 µm grains and 7 % on a 0.1 mm one).  Stage 2 (loading):
the upper plate moves at ``-plate_velocity`` along x, still under σn; the lower plate is
fixed.
The upper half is driven towards -x so that slip, ``-(u_up - u_lo) . x``, is positive,
as on the sawcut (tangent +x).

Measurements: ``shear_stress_applied`` τ and ``normal_stress_applied`` σ are the upper
plate's forces over L (the block's reaction), the apparent friction is τ / σ;
``load_point_displacement`` is the plate's travel since stage 2 began, and the "axial
strain" of a shear run is that travel over the distance between the plates (the stack's
engineering shear strain).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..contact.czm import CZMParams
from ..continuum.fem import ElasticMaterial, add_continuum
from ..continuum.mesh import graded_mesh
from ..grains.layer import SURFACES, grain_layer, layer_tessellation, surface_envelope
from ..integration.dynamics import DAMPING_SCHEMES, DEVICES, Simulation
from ..integration.stages import Confinement, Loading
from ..loading.absorbing import add_absorbing_layer, segments_on_line
from ._common import PLATE_LAYER_R0, floor_digits, merge_grains, segment_points
from ._registry import register_run

__all__ = ["SHEAR_HISTORY", "ShearRun", "ShearSpec", "shear_closing_gap"]

# history variables a shear run writes besides the fault runner's common ones
SHEAR_HISTORY = {
    "shear_stress_applied": ("Pa", "upper plate's shear force over the fault length"),
    "normal_stress_applied": ("Pa", "upper plate's normal force over the fault length"),
    "load_point_displacement": ("m", "travel of the upper plate since the loading began"),
}


@dataclass(frozen=True)
class ShearSpec:
    """Parameters of a periodic direct-shear assembly (SI units).

    Lengths [m], stresses and moduli [Pa], densities [kg/m^3], velocities [m/s],
    ``shear_stiffness`` [Pa/m].
    """

    length: float = 2e-3
    layer_thickness: float = 200e-6
    grain_size: float = 50e-6
    sample_thickness: float = 500e-6
    block_height: float = 1e-3
    density: float = 2700.0
    youngs_modulus: float = 70e9
    poisson_ratio: float = 0.29
    czm: CZMParams = field(default_factory=lambda: CZMParams(7.84e14, 50e6, 10e6, 1e-6, 2e-6))
    normal_stress: float = 50e6
    plate_velocity: float = 0.3
    shear_stiffness: float = 5e12
    block_density: float = 2700.0
    absorbing_thickness: float | None = None  # default: half the block height
    initial_gap: float | None = None  # default: 2 % of a grain
    mesh_growth: float = 1.2
    mesh_h_max: float | None = None  # default: L / 10
    seed: int = 0
    lloyd_iterations: int = 10
    fault_surface: str = "grains"
    time_step_bound: str = "eigen"
    contact_margin: float | None = None
    damping: str = "explicit"  # of the contact dashpots: "explicit" or "split"
    device: str = "cpu"  # where the time loop runs: "cpu" or "cuda" (Simulation.device)
    czm_weighting: str = "per_side"  # grain interfaces: "per_side" or "shared"
    servo_time: float = 2e-6  # [s] response time of the normal-load servo
    servo_speed: float = 1.0  # [m/s] its largest plate speed

    def __post_init__(self):
        if self.damping not in DAMPING_SCHEMES:
            raise ValueError(
                f"shear damping is {self.damping!r}; expected one of {DAMPING_SCHEMES}"
            )
        if self.device not in DEVICES:
            raise ValueError(f"shear device is {self.device!r}; expected one of {DEVICES}")
        if self.device == "cuda" and self.damping != "explicit":
            raise ValueError(f"shear device 'cuda' needs damping 'explicit'; got {self.damping!r}")
        if self.time_step_bound not in ("eigen", "gershgorin"):
            raise ValueError(
                f"shear time_step_bound is {self.time_step_bound!r}; expected 'eigen' or "
                "'gershgorin'"
            )
        if self.fault_surface not in SURFACES:
            raise ValueError(
                f"shear fault_surface is {self.fault_surface!r}; expected one of {SURFACES}"
            )
        for name in ("length", "layer_thickness", "grain_size", "sample_thickness",
                     "block_height", "density", "youngs_modulus", "shear_stiffness",
                     "block_density"):  # fmt: skip
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"shear {name} is {v!r}; expected a positive number")
        if self.length < 8 * self.grain_size:
            raise ValueError(
                f"shear length {self.length!r} m is below 8 grains of {self.grain_size!r} m; "
                "expected a period of many grains (contacts see one image of each body)"
            )
        if self.layer_thickness < 2 * self.grain_size:
            raise ValueError(
                f"shear layer_thickness {self.layer_thickness!r} m is below two grains of "
                f"{self.grain_size!r} m; expected at least two"
            )

    @property
    def block_shear_modulus(self) -> float:
        """G_b = 2 H_b k of the loading blocks [Pa]."""
        return 2.0 * self.block_height * self.shear_stiffness


def shear_closing_gap(lower, upper, length: float, gap: float) -> float:
    """How high above the lower layer's plane the upper layer's plane starts: the least
    height that leaves the upper surface ``gap`` clear of the lower one everywhere [m].

    The upper layer is its tessellation turned by 180° (its abscissa x maps to L - x), so
    the clearance needed is :math:`\\max_x [e_l(x) + e_u(L - x)]` plus ``gap``, with e a
    layer's surface height above its plane; both envelopes are periodic and piecewise
    linear, so the maximum lies at a vertex abscissa of one of them, sampled exactly."""
    xs = np.concatenate([lower.vertices[:, 0], length - upper.vertices[:, 0]]) % length
    xs = np.unique(xs)
    e_l = surface_envelope(lower, xs) - lower.height
    e_u = surface_envelope(upper, (length - xs) % length) - upper.height
    return float(gap + np.max(e_l + e_u))


@register_run("shear", fault=True)
class ShearRun:
    """The assembled periodic shear scene, with its measurements and stages (the stage
    driver's and the fault runner's interface, like
    :class:`~labquake.solver.experiments.sawcut.SawcutRun`).

    Attributes
    ----------
    sim : Simulation
    lower, upper : ContinuumPart
        The two halves' continua (sample and loading block in one mesh each).
    plates : dict
        ``{"lower": points, "upper": points}``: the outer faces' points.
    geometry : dict
        ``origin`` (the fault frame's, (0, 0)), ``fault_length`` (= L), ``gap`` (the
        upper plane's starting height).
    stage : str
        ``"isotropic"`` (normal loading) or ``"loading"``.
    """

    HISTORY = SHEAR_HISTORY

    def __init__(self, spec: ShearSpec, time_step: float | None = None, **sim_options):
        self.spec = s = spec
        L, tk, d = s.length, s.layer_thickness, s.grain_size
        mat = ElasticMaterial(s.youngs_modulus, s.poisson_ratio, s.density)
        g_b = s.block_shear_modulus
        self.block_material = ElasticMaterial(2.0 * g_b * (1.0 + s.poisson_ratio),
                                              s.poisson_ratio, s.block_density)  # fmt: skip
        gap = 0.02 * d if s.initial_gap is None else s.initial_gap
        tess = [layer_tessellation(L, tk, d, seed, surface=s.fault_surface,
                                   lloyd_iterations=s.lloyd_iterations, periodic=True)
                for seed in (s.seed, s.seed + 1)]  # fmt: skip
        self._tessellations = tess
        lift = shear_closing_gap(tess[0], tess[1], L, gap)
        self.geometry = {
            "origin": np.zeros(2),
            "fault_length": float(L),
            "gap": lift,
            "tangent": np.array([1.0, 0.0]),
            "normal": np.array([0.0, 1.0]),
        }
        lower_band = grain_layer(L, tk, d, s.density, angle_deg=0.0, origin=(0.0, 0.0),
                                 side="below", tessellation=tess[0])  # fmt: skip
        upper_band = grain_layer(L, tk, d, s.density, angle_deg=180.0, origin=(L, lift),
                                 side="below", tessellation=tess[1])  # fmt: skip
        model = merge_grains(lower_band, upper_band)
        model.period = float(L)
        h_max = L / 10 if s.mesh_h_max is None else s.mesh_h_max
        depth = s.sample_thickness + s.block_height
        y_lo = -tk - depth
        y_up = lift + tk + depth
        self.y_plates = (y_lo, y_up)
        mesh_lo = graded_mesh(np.array([[0.0, y_lo], [L, y_lo], [L, -tk], [0.0, -tk]]), d,
                              frontier=2, growth=s.mesh_growth, h_max=h_max, seed=s.seed,
                              periodic=True)  # fmt: skip
        mesh_up = graded_mesh(np.array([[0.0, lift + tk], [L, lift + tk], [L, y_up],
                                        [0.0, y_up]]), d, frontier=0, growth=s.mesh_growth,
                              h_max=h_max, seed=s.seed + 1, periodic=True)  # fmt: skip
        parts = []
        for mesh, face in ((mesh_lo, -tk), (mesh_up, lift + tk)):
            c = mesh.nodes[mesh.triangles].mean(axis=1)
            which = (np.abs(c[:, 1] - face) > s.sample_thickness).astype(np.int64)
            model, part = add_continuum(model, mesh, [mat, self.block_material],
                                        element_material=which)  # fmt: skip
            parts.append(part)
        self.lower, self.upper = parts
        self.model = model
        tol = 1e-9 * d
        face_lo = segments_on_line(model, self.lower.segments, (0.0, y_lo), (0, 1), tol)
        face_up = segments_on_line(model, self.upper.segments, (0.0, y_up), (0, 1), tol)
        self.plate_segments = {"lower": face_lo, "upper": face_up}
        self.plates = {k: segment_points(model, v) for k, v in self.plate_segments.items()}
        la = 0.5 * s.block_height if s.absorbing_thickness is None else s.absorbing_thickness
        cp = self.block_material.p_wave_speed
        for part, y, nrm, plate in ((self.lower, y_lo, 1.0, "lower"),
                                    (self.upper, y_up, -1.0, "upper")):  # fmt: skip
            add_absorbing_layer(model, part.points, origin=(0.0, y), inward_normal=(0.0, nrm),
                                thickness=la, wave_speed=cp, reflection=PLATE_LAYER_R0,
                                power=2.0, reference_point=int(self.plates[plate][0]))  # fmt: skip
        self.reference = None
        self.step_bound = None
        self.plate_start = None
        dt = 1e-12 if time_step is None else time_step
        sim_options.setdefault("damping", s.damping)
        sim_options.setdefault("czm_weighting", s.czm_weighting)
        if s.contact_margin is not None:
            sim_options.setdefault("margin", s.contact_margin)
        self.sim = Simulation(model, s.czm, dt, **sim_options)
        self.sim.device = s.device
        if time_step is None:
            if s.time_step_bound == "eigen":
                bound = self.sim.use_eigen_step_bound()
            else:
                bound = self.sim.critical_time_step()
            self.step_bound = bound
            self.sim.dt = floor_digits(0.8 * bound, 3)
        sim = self.sim
        sim.hold_points(self.plates["lower"], directions=(0, 1), velocity=0.0)
        # stage 1: the upper plate is servo-controlled in y and free along the fault (one
        # rigid body), so that the halves settle with no shear on the fault, as a direct-
        # shear press applies the normal load with its shear actuator at zero force
        sim.hold_points(self.plates["upper"], directions=(1,), velocity=0.0)
        self.plate_group = sim.add_rigid_group(self.plates["upper"])
        # the normal load's servo: the stack's normal stiffness per fault area (plane
        # strain, constrained moduli in series; the layers counted as marble)
        m_s = mat.lame_lambda + 2 * mat.shear_modulus
        m_b = self.block_material.lame_lambda + 2 * self.block_material.shear_modulus
        self.normal_stiffness = 1.0 / (2 * (s.sample_thickness + tk) / m_s
                                       + 2 * s.block_height / m_b)  # fmt: skip
        # the servo (inside the time loop, on the global step count, so that a resumed run
        # is bitwise the uninterrupted one): v_y = -(σn - σ) / (k_n τ_s), capped, updated
        # 20 times per response time.  (A plate left free under a pressure, as in the
        # sawcut's stage 1, coupled to the absorbing layer that references it, fed energy
        # into the stack once sheared: the layer's drag on its points has no reaction on
        # the plate; the work of the plates reached 1600 J/m in 30 µs.)
        self.servo_every = max(1, round(s.servo_time / (20.0 * sim.dt)))
        sim.set_servo(self.plates["upper"], s.normal_stress * L, self.normal_stiffness * L,
                      s.servo_time, s.servo_speed, self.servo_every)  # fmt: skip
        # the continua close on themselves: each side node moves with its image
        in_plate = np.concatenate(list(self.plates.values()))
        self.periodic_groups = []
        for part in (self.lower, self.upper):
            for left, right in part.periodic_pairs:
                if left in in_plate or right in in_plate:
                    continue  # moves with its plate already
                self.periodic_groups.append(sim.add_rigid_group([left, right]))
        self.stage = "isotropic"

    # -- stages ---------------------------------------------------------------------------
    def start_loading(self):
        """Stage 2: the upper plate at ``-plate_velocity`` along x, still under σn."""
        self.sim.hold_points(self.plates["upper"], directions=(0,),
                             velocity=-self.spec.plate_velocity)  # fmt: skip
        self.stage = "loading"

    def advance(self, n_steps: int):
        self.sim.run(n_steps)

    def stages(self, isotropic_duration: float, loading_duration: float,
               isotropic_damping: float | None = None, tolerance: float = 0.02):  # fmt: skip
        s = self.spec
        return [
            Confinement(max_duration=isotropic_duration, tolerance=tolerance,
                        rest_speed=1e-3 * s.plate_velocity,
                        damping=isotropic_damping or self.default_isotropic_damping()),
            Loading(duration=loading_duration, velocity=s.plate_velocity),
        ]  # fmt: skip

    def default_isotropic_damping(self) -> float:
        """Twice the angular frequency of the stack's lowest normal mode, π c_P / H over
        the distance H between the plates [1/s]: stage 1's global damping unless given."""
        s = self.spec
        c = ElasticMaterial(s.youngs_modulus, s.poisson_ratio, s.density).p_wave_speed
        return float(np.pi * c / (self.y_plates[1] - self.y_plates[0]))

    def begin(self, stage):
        if isinstance(stage, Loading):
            self.start_loading()
            self.reference = self.plate_gap()
            self.plate_start = float(self.model.point_q[self.plates["upper"][0], 0])
        self.sim.global_damping = stage.damping

    def confinement_error(self) -> float:
        """Departure of the upper plate's reaction from (τ, σ) = (0, σn), over σn."""
        tau, sig = self.plate_stress()
        sn = self.spec.normal_stress
        return float(max(abs(sig - sn), abs(tau)) / sn)

    def plate_speed(self) -> float:
        v = self.model.point_v
        return float(max(np.abs(v[pts]).max() for pts in self.plates.values()))

    def reference_height(self) -> float:
        return self.reference

    def plate_gap(self) -> float:
        q = self.model.point_q
        return float(q[self.plates["upper"], 1].mean() - q[self.plates["lower"], 1].mean())

    # -- measurements ---------------------------------------------------------------------
    def plate_stress(self) -> np.ndarray:
        """(τ, σ) [Pa]: the upper block's force on the upper plate over L, τ along +x
        (resisting the plate's -x drive), σ along +y (compression positive)."""
        return self.sim.body_reaction(self.plates["upper"]) / self.spec.length

    def load_point_displacement(self) -> float:
        """Travel of the upper plate along -x since the loading began [m]."""
        if self.plate_start is None:
            return 0.0
        return self.plate_start - float(self.model.point_q[self.plates["upper"][0], 0])

    def axial_strain(self) -> float:
        """The stack's engineering shear strain: load-point travel over the plates'
        distance [1] (0 before the loading)."""
        if self.reference is None:
            return 0.0
        return self.load_point_displacement() / self.reference

    def loading_history(self) -> dict:
        """The loading quantities of the run file's history (see the module notes)."""
        tau, sig = self.plate_stress()
        return {
            "sigma1": float(sig),
            "sigma3": float(self.spec.normal_stress),
            "axial_strain": self.axial_strain(),
            "friction_apparent": float(tau / sig) if sig > 0 else np.nan,
            "shear_stress_applied": float(tau),
            "normal_stress_applied": float(sig),
            "load_point_displacement": self.load_point_displacement(),
        }
