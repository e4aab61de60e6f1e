r"""The sawcut sample in the press (Section III, Figures 5 and 7, Table 2 of the seed paper).

A rectangle W x H of marble cut through its centre by a fault at θ from the horizontal.
Each half-sample is an elastic continuum (linear triangles, graded: about one grain along
the grain layer) whose first T (``layer_thickness``) below the fault surface is a band of
bonded polygonal grains, tessellated in the fault's own frame and tied to the continuum.
The halves sit between two elastic loading blocks (modulus from the apparatus stiffness,
absorbing layers next to the plates, frictional contact with the sample) driven by rigid
plates made of the blocks' outer-face nodes.

Geometry, in the fault frame (origin at the fault's left end on the sample's side x = 0,
tangent t at θ, normal n = t turned +90°, towards the upper half):

* fault length :math:`L = W / \cos\theta`;
* the lower band is ``[0, s_1] x [-T, 0]`` with :math:`s_1 = L - T\tan\theta - d`: its ends
  are perpendicular to the fault (exact straight sides of the tessellation), and both of
  its far corners lie inside the sample; the continuum fills the two wedges between the
  band's ends and the sample's sides, tied to the band's end faces as to its frontier (so
  the lower continuum is a non-convex heptagon) and, at the right end, exposes a short
  piece ``[s_1, L]`` of the fault surface;
* the upper half is the lower one turned by 180° about the sample's centre (its own
  tessellation seed), shifted by ``initial_gap`` along n: the halves start apart and the
  isotropic stage presses them together.

The loading blocks are W wide (``block_width``) and :math:`H_b` high; two in series have
the stiffness :math:`k_{app} = E_b' W_b / (2 H_b)` per width, with
:math:`E_b' = E_b / (1 - \nu_b^2)` the plane-strain modulus in uniaxial stress.  The blocks
stand for the press's compliance along the load; across it, where they touch the sample
through friction, they stand for the press's steel pistons.  By default their Poisson ratio
makes their lateral expansion under an axial stress increment that of a steel piston
(E = 200 GPa, ν = 0.3, :data:`PISTON`): in plane strain with the lateral stress held,
:math:`\varepsilon_{xx} / \Delta\sigma_{yy} = \nu (1 + \nu) / E = \nu_b / ((1 - \nu_b) E_b')`,
so :math:`\nu_b / (1 - \nu_b) = E_b' \nu_s (1 + \nu_s) / E_s` (ν_b ≈ 0.04 at E_b' = 20 GPa).
The pistons expand sideways 0.36 times as much as marble (ν = 0.29, E = 70 GPa) and so,
through the block friction, hold the sample's ends in as a press does; a block of the
sample's bulk modulus instead (ν_b = 0.458 at E_b' = 20 GPa) expanded 7.9 times as much as
the sample and dragged its ends outward.  Under the isotropic σ3 the interfaces carry no
friction (stage 1), so the blocks' other bulk modulus shears nothing.

Isotropic stage (stage 1): σ3 acts as a follower pressure on the lateral sides of the
half-samples and (``confine_blocks``) of the blocks, and on the plates with the factor
that makes the sample's stress isotropic.  The vertical balance of a plate and its block,
with the block's lateral pressure horizontal, is :math:`p\, W_b = \sigma_{yy} W`; the
halves are in equilibrium under the uniform state σ = -σ3 I whatever θ (the fault carries
σ3 n, whose horizontal part balances the unequal lateral sides of each half, its
vertical part the plate), so

.. math:: p_{plate} = \sigma_3\, W / W_b .

The plates are pressure-controlled in y and guided (held) in x.  The halves close their
initial gap along n, which moves them sideways against the blocks: a gap of a quarter grain
left a mean shear stress of 11 % of σ3 in the sample with the blocks frictional from the
start, the default 2 % of a grain 0.7 % (plates left free in x instead let the blocks creep
sideways on the sample, overdamped, for tens of µs).  So the block interfaces start
frictionless, and the pistons grip once the halves have closed (:meth:`SawcutRun.closed`:
the upper plate carries 90 % of its load through the sample and the plates close slower
than :data:`GRIP_SPEED` × the loading velocity).  Left frictionless, the closed halves of a
rough fault would not come to rest: its broken contacts carry at most P_res in shear
whatever their normal stress, so the net slope of the asperities that touch (of a few
degrees on a hundred contacts) drives them along the fault, resisted by damping alone.
Gripped, the pistons hold that slope, the plates stop closing within a few µs, and the
stage ends on its criterion (:meth:`SawcutRun.confinement_error`, the plates' closing
speed).  Loading stage (stage 2): the lower plate is fixed, the upper one moves down at
``plate_velocity``, both still guided in x.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..contact._kernels import LAW_BLOCK
from ..contact.czm import CZMParams
from ..continuum.fem import ElasticMaterial, add_continuum
from ..continuum.mesh import MeshError, graded_mesh
from ..grains.layer import SURFACES, fault_frame, grain_layer, layer_tessellation, surface_envelope
from ..integration.dynamics import DAMPING_SCHEMES, DEVICES, Simulation
from ..integration.stages import Confinement, Loading
from ..loading.absorbing import add_absorbing_layer, segments_on_line
from ._common import PLATE_LAYER_R0, floor_digits, friction_apparent, merge_grains, segment_points
from ._registry import register_run

__all__ = ["PISTON", "SawcutRun", "SawcutSpec", "block_material", "sawcut_geometry"]

# the press's pistons, whose lateral expansion the loading blocks have by default (steel)
PISTON = ElasticMaterial(200e9, 0.3, 7850.0)


# stage 1: the pistons grip once the plates close slower than this times the loading velocity
GRIP_SPEED = 0.01


@dataclass(frozen=True)
class SawcutSpec:
    """Parameters of a sawcut assembly (SI units; defaults: a reduced S sample).

    Lengths [m], stresses and moduli [Pa], densities [kg/m^3], velocities [m/s].
    """

    width: float = 2e-3
    height: float = 4e-3
    fault_angle_deg: float = 60.0
    layer_thickness: float = 200e-6
    grain_size: float = 50e-6
    density: float = 2700.0
    youngs_modulus: float = 70e9
    poisson_ratio: float = 0.29
    czm: CZMParams = field(default_factory=lambda: CZMParams(7.84e14, 50e6, 10e6, 1e-6, 2e-6))
    sigma3: float = 45e6
    plate_velocity: float = 0.1
    block_height: float = 1e-3
    block_width: float | None = None
    apparatus_stiffness: float = 2e10  # N/m per metre of width
    block_poisson_ratio: float | None = None  # default: a steel piston's lateral expansion
    block_density: float = 2700.0
    block_friction: float = 0.3
    confine_blocks: bool = True
    absorbing_thickness: float | None = None  # default: half the block height
    initial_gap: float | None = None  # default: 2 % of a grain
    mesh_growth: float = 1.2
    mesh_h_max: float | None = None  # default: W / 10
    corotational: bool = False
    seed: int = 0
    lloyd_iterations: int = 10
    fault_surface: str = "grains"  # "grains" (the paper's) or "flat" (grains cut straight)
    time_step_bound: str = "eigen"  # "eigen" (Lanczos) or "gershgorin" (row sums, safe)
    contact_margin: float | None = None  # Verlet margin [m] (default: the Simulation's)
    damping: str = "explicit"  # of the contact dashpots: "explicit" or "split"
    device: str = "cpu"  # where the time loop runs: "cpu" or "cuda" (Simulation.device)
    czm_weighting: str = "per_side"  # grain interfaces: "per_side" or "shared"

    def __post_init__(self):
        if self.damping not in DAMPING_SCHEMES:
            raise ValueError(
                f"sawcut damping is {self.damping!r}; expected one of {DAMPING_SCHEMES}"
            )
        if self.device not in DEVICES:
            raise ValueError(f"sawcut device is {self.device!r}; expected one of {DEVICES}")
        if self.device == "cuda" and self.damping != "explicit":
            raise ValueError(f"sawcut device 'cuda' needs damping 'explicit'; got {self.damping!r}")
        if self.time_step_bound not in ("eigen", "gershgorin"):
            raise ValueError(
                f"sawcut time_step_bound is {self.time_step_bound!r}; expected 'eigen' or "
                "'gershgorin'"
            )
        if self.fault_surface not in SURFACES:
            raise ValueError(
                f"sawcut fault_surface is {self.fault_surface!r}; expected one of {SURFACES}"
            )
        for name in ("width", "height", "layer_thickness", "grain_size", "density",
                     "youngs_modulus", "block_height", "apparatus_stiffness",
                     "block_density"):  # fmt: skip
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"sawcut {name} is {v!r}; expected a positive number")
        if not 0.0 < self.fault_angle_deg < 90.0:
            raise ValueError(
                f"sawcut fault_angle_deg is {self.fault_angle_deg!r}; expected 0 < θ < 90"
            )
        g = sawcut_geometry(self)
        corner = g["y_left"] - self.layer_thickness * np.cos(np.radians(self.fault_angle_deg))
        if corner <= self.grain_size:
            raise ValueError(
                f"the fault at {self.fault_angle_deg} deg and its {self.layer_thickness} m "
                f"layers do not fit in the {self.width} x {self.height} m sample (the lower "
                f"band's corner is {corner:.3g} m above its base; expected > one grain): "
                "expected height > width tan θ plus the layers"
            )


def block_material(plane_modulus, poisson_ratio=None, density=2700.0, piston=PISTON):
    """Loading-block material of plane-strain modulus E' = ``plane_modulus`` [Pa]; its
    Poisson ratio given, or (None) the one whose lateral expansion under an axial stress
    increment is the ``piston``'s (the module notes)."""
    if poisson_ratio is None:
        nu_s = piston.poisson_ratio
        c = plane_modulus * nu_s * (1 + nu_s) / piston.youngs_modulus
        if not c < 1.0:
            raise ValueError(
                f"block plane-strain modulus {plane_modulus:.3g} Pa is not below "
                f"{plane_modulus / c:.3g} Pa: no Poisson ratio < 0.5 gives the blocks the "
                "lateral expansion of a steel piston; give block_poisson_ratio"
            )
        poisson_ratio = c / (1.0 + c)
    if not 0.0 <= poisson_ratio < 0.5:
        raise ValueError(
            f"block_poisson_ratio is {poisson_ratio!r}; expected 0 <= ν < 0.5 (plane strain)"
        )
    e = plane_modulus * (1 - poisson_ratio**2)
    return ElasticMaterial(e, poisson_ratio, density)


def _surface_overlap(lower, upper, fault_length, offset=0.0) -> float:
    """How far the two layers' rough surfaces would interpenetrate with their nominal
    planes together and the upper half moved by ``offset`` along the fault:
    ``max_x [e_l(x) + e_u(L - x + offset)]`` over the abscissae both halves cover, with
    ``e`` a layer's surface height above its plane (0 on the continuum's flat exposed
    pieces) [m].

    Both envelopes are piecewise linear with breakpoints at cell vertices, so the maximum
    of their sum lies at a vertex of one of them: those abscissae are sampled exactly."""
    s1 = lower.width

    def surface_x(t):
        return t.vertices[t.vertices[:, 1] > t.height - 2.0 * np.sqrt(t.width * t.height
                                                                      / t.n_cells), 0]  # fmt: skip

    x = np.concatenate([surface_x(lower), fault_length + offset - surface_x(upper),
                        [0.0, s1, fault_length, fault_length + offset - s1, offset]])  # fmt: skip
    x = np.unique(x)
    u = fault_length - x + offset  # the upper layer's own abscissa
    x, u = x[(x >= 0) & (x <= fault_length) & (u >= 0) & (u <= fault_length)], u[
        (x >= 0) & (x <= fault_length) & (u >= 0) & (u <= fault_length)]  # fmt: skip
    e_l = np.where(x > s1, 0.0, surface_envelope(lower, np.minimum(x, s1)) - lower.height)
    e_u = np.where(u > s1, 0.0, surface_envelope(upper, np.minimum(u, s1)) - upper.height)
    return float(np.max(e_l + e_u))


def _closing_shift(lower, upper, spec, geometry, gap) -> np.ndarray:
    """Where the upper half starts: moved straight up (so that it closes on the lower half
    without sliding sideways on its block) by the least ``s`` that leaves its surface
    ``gap`` clear of the lower one's everywhere.

    Moving up by s separates the planes by s cos θ and offsets the surfaces by s sin θ along
    the fault, so s is the least root of ``s cos θ = gap + overlap(s sin θ)``: found on a
    scan of s in steps of d/100 with the envelopes sampled every d/200, then made exact
    (clear by at least ``gap``, by at most ``gap`` + a few hundredths of a grain)."""
    th = np.radians(spec.fault_angle_deg)
    d, length, s1 = spec.grain_size, geometry["fault_length"], lower.width
    x = np.linspace(0.0, length, int(np.ceil(200 * length / d)) + 1)
    inside = x <= s1
    e_l = np.zeros_like(x)
    e_u = np.zeros_like(x)
    e_l[inside] = surface_envelope(lower, x[inside]) - lower.height
    e_u[inside] = surface_envelope(upper, x[inside]) - upper.height
    bound = (gap + 2.0 * d) / np.cos(th)  # clear of any two half-grain peaks
    s = bound
    for trial in np.arange(gap / np.cos(th), bound, 0.01 * d):
        u = length - x + trial * np.sin(th)
        ok = u <= length
        over = np.max(e_l[ok] + np.interp(u[ok], x, e_u))
        if trial * np.cos(th) >= gap + over:
            s = trial
            break
    for _ in range(20):  # the sampled envelopes may miss a peak's tip by a little
        short = gap + _surface_overlap(lower, upper, length, s * np.sin(th)) - s * np.cos(th)
        if short <= 0.0:
            break
        s += short / np.cos(th) + 1e-4 * d
    return np.array([0.0, s])


def sawcut_geometry(spec: SawcutSpec) -> dict:
    """Corner points of the lower half (the upper one is its point reflection)."""
    w, h, tk, d = spec.width, spec.height, spec.layer_thickness, spec.grain_size
    th = np.radians(spec.fault_angle_deg)
    t, n, _ = fault_frame(spec.fault_angle_deg)
    y_left = 0.5 * h - 0.5 * w * np.tan(th)
    y_right = 0.5 * h + 0.5 * w * np.tan(th)
    length = w / np.cos(th)
    o = np.array([0.0, y_left])
    s1 = length - tk * np.tan(th) - d
    p0, p1 = o, o + s1 * t
    b0, b1 = o - tk * n, o + s1 * t - tk * n
    polygon = np.array([[0.0, 0.0], [w, 0.0], [w, y_right], p1, b1, b0, p0])
    return {
        "tangent": t,
        "normal": n,
        "origin": o,
        "y_left": y_left,
        "y_right": y_right,
        "fault_length": length,
        "band_length": s1,
        "lower_polygon": polygon,
        "frontier_edge": 4,  # b1 -> b0
        "centre": np.array([0.5 * w, 0.5 * h]),
    }


def _unmeshed(spec: SawcutSpec, g: dict, h_max: float, exc: Exception) -> str:
    """What to tell of a half-sample the mesher failed on: the keys that shape it."""
    # the band's corner nearest the sample's side: tk sin(theta) from it, a sliver of the
    # sample between them at a shallow fault
    side_gap = float(g["lower_polygon"][5, 0])
    sliver = (
        f"; the grain band's end is {side_gap:.3g} m from the sample's side, far below one "
        f"grain ({spec.grain_size:.3g} m): a steeper fault avoids that sliver"
        if side_gap < spec.grain_size else ""
    )  # fmt: skip
    return (
        f"sawcut: the half-samples cannot be meshed with fault_angle_deg = "
        f"{spec.fault_angle_deg!r}, layer_thickness = {spec.layer_thickness!r} m, "
        f"mesh_growth = {spec.mesh_growth!r} and mesh_h_max = {h_max:.3g} m ({exc}){sliver}; "
        "expected a geometry the mesher can follow: try a smaller mesh_growth or mesh_h_max"
    )


@register_run("sawcut", fault=True)
class SawcutRun:
    """The assembled sawcut sample in the press, with its measurements and stages.

    Attributes
    ----------
    sim : Simulation
    lower, upper : ContinuumPart
        The half-samples' continua.
    lower_block, upper_block : ContinuumPart
    plates : dict
        ``{"lower": points, "upper": points}``: the blocks' outer-face points.
    stage : str
        ``"isotropic"`` or ``"loading"``.
    """

    def __init__(self, spec: SawcutSpec, time_step: float | None = None, **sim_options):
        self.spec = s = spec
        g = self.geometry = sawcut_geometry(s)
        c = g["centre"]
        mat = ElasticMaterial(s.youngs_modulus, s.poisson_ratio, s.density)
        wb = s.width if s.block_width is None else s.block_width
        self.block_material = block_material(
            2.0 * s.block_height * s.apparatus_stiffness / wb, s.block_poisson_ratio,
            s.block_density,
        )  # fmt: skip
        # apart, but by less than the contact margin (the fault's contacts exist from the
        # start, born broken) and more than the bond tolerance (the halves are not welded)
        gap = 0.02 * s.grain_size if s.initial_gap is None else s.initial_gap
        # grains: the lower band in the fault frame, the upper one turned by 180 degrees
        tess = [layer_tessellation(g["band_length"], s.layer_thickness, s.grain_size, seed,
                                   surface=s.fault_surface,
                                   lloyd_iterations=s.lloyd_iterations)
                for seed in (s.seed, s.seed + 1)]  # fmt: skip
        # the upper half starts above the lower one, clear of its highest asperity
        self._tessellations = tess
        shift = _closing_shift(tess[0], tess[1], s, g, gap)
        self.initial_shift = shift
        h_max = s.width / 10 if s.mesh_h_max is None else s.mesh_h_max
        lower_band = grain_layer(g["band_length"], s.layer_thickness, s.grain_size, s.density,
                                 angle_deg=s.fault_angle_deg, origin=g["origin"],
                                 side="below", tessellation=tess[0])  # fmt: skip
        upper_band = grain_layer(g["band_length"], s.layer_thickness, s.grain_size, s.density,
                                 angle_deg=s.fault_angle_deg + 180.0,
                                 origin=2 * c - g["origin"] + shift, side="below",
                                 tessellation=tess[1])  # fmt: skip
        model = merge_grains(lower_band, upper_band)
        poly_lo = g["lower_polygon"]
        poly_up = 2 * c - poly_lo + shift
        try:
            mesh_lo = graded_mesh(poly_lo, s.grain_size, frontier=g["frontier_edge"],
                                  growth=s.mesh_growth, h_max=h_max, seed=s.seed)  # fmt: skip
            mesh_up = graded_mesh(poly_up, s.grain_size, frontier=g["frontier_edge"],
                                  growth=s.mesh_growth, h_max=h_max, seed=s.seed + 1)  # fmt: skip
        except MeshError as exc:
            raise MeshError(_unmeshed(s, g, h_max, exc)) from exc
        model, self.lower = add_continuum(model, mesh_lo, mat, corotational=s.corotational)
        model, self.upper = add_continuum(model, mesh_up, mat, corotational=s.corotational)
        # loading blocks, fine (h_max) along the sample, on a uniform mesh
        x0 = 0.5 * (s.width - wb)
        hb = s.block_height
        blo = np.array([[x0, -hb], [x0 + wb, -hb], [x0 + wb, 0.0], [x0, 0.0]])
        bup = np.array([[x0, s.height], [x0 + wb, s.height], [x0 + wb, s.height + hb],
                        [x0, s.height + hb]]) + shift  # fmt: skip
        h_block = min(h_max, hb / 4)
        model, self.lower_block = add_continuum(
            model, graded_mesh(blo, h_block, frontier=2, growth=1.0, seed=s.seed + 2),
            self.block_material, corotational=s.corotational,
        )  # fmt: skip
        model, self.upper_block = add_continuum(
            model, graded_mesh(bup, h_block, frontier=0, growth=1.0, seed=s.seed + 3),
            self.block_material, corotational=s.corotational,
        )  # fmt: skip
        self.model = model
        tol = 1e-9 * s.grain_size
        # absorbing layers in the blocks, next to the plates
        la = 0.5 * hb if s.absorbing_thickness is None else s.absorbing_thickness
        cp = self.block_material.p_wave_speed
        # boundaries: plate faces, lateral sides
        face_lo = segments_on_line(model, self.lower_block.segments, (0.0, -hb), (0, 1), tol)
        face_up = segments_on_line(model, self.upper_block.segments,
                                   (0.0, s.height + hb + shift[1]), (0, 1), tol)  # fmt: skip
        self.plate_segments = {"lower": face_lo, "upper": face_up}
        self.plates = {k: segment_points(model, v) for k, v in self.plate_segments.items()}
        # against a rigid plate no dashpot helps: a stronger layer (R0 = 0.03, p = 2: 4.5 %
        # reflected at two wavelengths of thickness, 9-12 % at one; docs/continuum.md)
        for part, y, nrm, plate in ((self.lower_block, -hb, 1.0, "lower"),
                                    (self.upper_block, s.height + hb + shift[1], -1.0,
                                     "upper")):  # fmt: skip
            add_absorbing_layer(model, part.points, origin=(0.0, y), inward_normal=(0.0, nrm),
                                thickness=la, wave_speed=cp, reflection=PLATE_LAYER_R0,
                                power=2.0, reference_point=int(self.plates[plate][0]))  # fmt: skip

        lateral = []
        sides = {"left": [], "right": []}
        for part, dx in ((self.lower, 0.0), (self.upper, shift[0])):
            for side, x in (("left", dx), ("right", s.width + dx)):
                lateral.append(segments_on_line(model, part.segments, (x, 0.0), (1, 0), tol))
                sides[side].append(segment_points(model, lateral[-1]))
        self.sample_sides = {k: np.concatenate(v) for k, v in sides.items()}
        if s.confine_blocks:
            for part, dx in ((self.lower_block, 0.0), (self.upper_block, shift[0])):
                for x in (x0 + dx, x0 + wb + dx):
                    lateral.append(segments_on_line(model, part.segments, (x, 0.0), (1, 0), tol))
        self.lateral_segments = np.concatenate(lateral)
        self.plate_pressure = s.sigma3 * s.width / wb
        bottom = segments_on_line(model, self.lower.segments, (0.0, 0.0), (0, 1), tol)
        top = segments_on_line(model, self.upper.segments, (0.0, s.height + shift[1]), (0, 1), tol)
        self.sample_faces = {"bottom": segment_points(model, bottom),
                             "top": segment_points(model, top)}  # fmt: skip
        self.reference = None
        self.step_bound = None  # the stable step bound measured at the start [s]
        dt = 1e-12 if time_step is None else time_step
        sim_options.setdefault("block_friction", s.block_friction)
        sim_options.setdefault("damping", s.damping)
        sim_options.setdefault("czm_weighting", s.czm_weighting)
        if s.contact_margin is not None:
            sim_options.setdefault("margin", s.contact_margin)
        self.sim = Simulation(model, s.czm, dt, **sim_options)
        self.sim.device = s.device
        if time_step is None:
            # the bound moves as contacts form and break (the fault closing): keep a margin;
            # three significant digits, so that the last bits of the eigenvalue solver (its
            # BLAS threads) cannot change the step, hence the run
            if s.time_step_bound == "eigen":
                bound = self.sim.use_eigen_step_bound()
            else:
                bound = self.sim.critical_time_step()
            self.step_bound = bound
            self.sim.dt = floor_digits(0.8 * bound, 3)
        for pts in self.plates.values():  # guided pistons: no lateral motion
            self.sim.hold_points(pts, directions=(0,), velocity=0.0)
        self.plate_groups = {k: self.sim.add_rigid_group(v) for k, v in self.plates.items()}
        self.stage = "isotropic"
        self._apply_loads()

    # -- loads and stages -------------------------------------------------------------------
    def _apply_loads(self):
        # stage 1 lets the halves close onto each other's asperities without dragging the
        # blocks sideways (that sheared the sample); the pistons grip once they have
        # closed (advance), and the interfaces stay frictional through the loading stage
        self.sim.law[LAW_BLOCK, 1] = 0.0 if self.stage == "isotropic" else self.spec.block_friction
        segs = [self.lateral_segments]
        p = [np.full(self.lateral_segments.size, self.spec.sigma3)]
        if self.stage == "isotropic":
            for face in self.plate_segments.values():
                segs.append(face)
                p.append(np.full(face.size, self.plate_pressure))
        self.sim.set_pressure(np.concatenate(segs), np.concatenate(p))

    def start_loading(self):
        """Stage 2: lower plate fixed, upper plate at ``-plate_velocity`` in y."""
        v = self.spec.plate_velocity
        self.sim.hold_points(self.plates["lower"], directions=(1,), velocity=0.0)
        self.sim.hold_points(self.plates["upper"], directions=(1,), velocity=-v)
        self.stage = "loading"
        self._apply_loads()

    def advance(self, n_steps: int):
        self.sim.run(n_steps)
        if self.stage == "isotropic" and not self.gripped and self.closed():
            self.grip()

    def closed(self) -> bool:
        """Whether the halves have closed: the upper plate carries nine tenths of its load
        through the sample and the plates close slower than :data:`GRIP_SPEED` × the loading
        velocity."""
        s = self.spec
        return (self.axial_stress() > 0.9 * s.sigma3
                and self.plate_speed() < GRIP_SPEED * s.plate_velocity)  # fmt: skip

    @property
    def gripped(self) -> bool:
        """Whether the block interfaces are frictional (the law table, which checkpoints
        keep, holds the state)."""
        return bool(self.sim.law[LAW_BLOCK, 1] > 0.0)

    def grip(self) -> None:
        """The pistons grip the sample: the block interfaces get their friction.  In stage
        1 this happens once the halves have closed (:meth:`closed`): frictionless, the
        closed halves would go on sliding along the fault, down the net slope of the few
        asperities that touch (a grain-scale rough fault of a hundred contacts has one of
        a few degrees), resisted only by damping."""
        self.sim.law[LAW_BLOCK, 1] = self.spec.block_friction

    # -- the stage driver's interface (labquake.solver.integration.stages) ---------
    def stages(self, isotropic_duration: float, loading_duration: float,
               isotropic_damping: float | None = None, tolerance: float = 0.02):  # fmt: skip
        """Stage 1 (isotropic, at most ``isotropic_duration``, damped by default at twice the
        angular frequency of the sample's lowest axial mode, ≈ π c_P / (2 H)), then loading
        for ``loading_duration``."""
        s = self.spec
        if isotropic_damping is None:
            isotropic_damping = self.default_isotropic_damping()
        return [
            Confinement(
                max_duration=isotropic_duration,
                tolerance=tolerance,
                rest_speed=1e-3 * s.plate_velocity,
                damping=isotropic_damping,
            ),
            Loading(duration=loading_duration, velocity=s.plate_velocity),
        ]

    def default_isotropic_damping(self) -> float:
        """Twice the angular frequency of the stack's lowest axial mode, π c_P / (H + 2 H_b)
        [1/s]: stage 1's global damping rate unless given."""
        s = self.spec
        c = ElasticMaterial(s.youngs_modulus, s.poisson_ratio, s.density).p_wave_speed
        return float(np.pi * c / (s.height + 2 * s.block_height))

    def begin(self, stage):
        if isinstance(stage, Loading):
            self.start_loading()
            self.reference = self.sample_height()
        self.sim.global_damping = stage.damping

    def confinement_error(self) -> float:
        """Departure of the plates' load from the confinement, over σ3: the upper plate's
        load per width against σ3 (the lateral stress is a follower pressure, σ3 by
        construction).  With :meth:`plate_speed` the stage driver's end of stage 1: the
        sample at rest under σ3.

        The shear the sample carries at rest, :meth:`sample_shear`, is not part of it:
        once the pistons grip it is what the asperities lock in, and no longer settling
        changes it.  Nor are the mean normal stresses of :meth:`mean_sample_stress`: the
        sample's outline is not loaded where the fault meets the sides (the halves stand
        apart there by the height of their asperities), which puts them a few percent
        from σ3 at rest on 50 µm grains."""
        s = self.spec
        return abs(self.axial_stress() - s.sigma3) / s.sigma3

    def axial_stress(self) -> float:
        """σ1 as the press measures it [Pa]: the upper plate's force over the sample width
        (compression > 0)."""
        return float(self.sim.body_reaction(self.plates["upper"])[1]) / self.spec.width

    def sample_shear(self) -> float:
        """Shear stress the sample carries [Pa], as a press measures it: the lateral force
        of the upper piston on the sample over its width (x towards +x on the sample)."""
        return float(-self.sim.body_reaction(self.plates["upper"])[0]) / self.spec.width

    def plate_speed(self) -> float:
        """Speed at which the plates close, |v_y(upper) − v_y(lower)| [m/s] (the stage
        driver's rest measure).  Both plates are pressure-controlled in stage 1, so the
        stack as a whole is free in y and drifts under any small imbalance of the loads
        (the lateral pressure on sides a fraction of a degree off vertical): a rigid motion
        that is no sign of the sample settling, left out."""
        v = self.model.point_v
        return float(abs(v[self.plates["upper"], 1].mean() - v[self.plates["lower"], 1].mean()))

    def sample_height(self) -> float:
        """Mean distance between the sample's top and bottom faces [m]."""
        q = self.model.point_q
        return float(
            q[self.sample_faces["top"], 1].mean() - q[self.sample_faces["bottom"], 1].mean()
        )

    def reference_height(self) -> float:
        return self.reference

    def axial_strain(self) -> float:
        """Shortening of the sample since the start of loading (> 0 in compression) [1]."""
        if self.reference is None:
            return 0.0
        return (self.reference - self.sample_height()) / self.reference

    # -- measurements -----------------------------------------------------------------------
    def sample_points(self) -> np.ndarray:
        return np.concatenate([self.lower.points, self.upper.points])

    def sample_bodies(self) -> np.ndarray:
        return np.arange(self.model.n_grains)

    def mean_sample_stress(self) -> np.ndarray:
        """Mean Cauchy stress of the sample (σxx, σyy, σxy) [Pa], tension positive, from the
        external forces on it (pressure and block contacts), as a press measures it:

        .. math:: \\bar\\sigma = \\frac{1}{A} \\sum_i \\mathrm{sym}(x_i \\otimes f_i),

        exact in static equilibrium, with the contacts' elastic forces (their dashpots act
        only on motion) and A the area inside the sample's outline, :meth:`sample_envelope`
        (not the area of its material: two rough surfaces pressed together leave voids
        between their asperities, and the material around them carries more than the
        applied stress).  Meant for the isotropic stage; once the halves have slid apart
        along the fault the outline is no longer a rectangle."""
        sim, m = self.sim, self.model
        fp, _ = sim.contact_forces_of_law(LAW_BLOCK, damping=False)
        pts = self.sample_points()
        f = fp[pts] + sim.point_fcat[pts, 2]  # block contacts + pressure
        x = m.point_q[pts]
        s = np.array([np.sum(x[:, 0] * f[:, 0]), np.sum(x[:, 1] * f[:, 1]),
                      0.5 * np.sum(x[:, 0] * f[:, 1] + x[:, 1] * f[:, 0])])  # fmt: skip
        return s / self.sample_envelope()

    def sample_envelope(self) -> float:
        """Area inside the sample's outline [m² per width]: the mean distance between its
        lateral sides times the mean distance between its top and bottom faces."""
        q = self.model.point_q
        width = q[self.sample_sides["right"], 0].mean() - q[self.sample_sides["left"], 0].mean()
        return float(width * self.sample_height())

    def plate_gap(self) -> float:
        q = self.model.point_q
        return float(q[self.plates["upper"], 1].mean() - q[self.plates["lower"], 1].mean())

    def loading_history(self) -> dict:
        """σ1 (the upper plate's force over the sample width, compression > 0), σ3, the
        axial strain and the apparent friction (Eqs. 1-3) for the run file's history."""
        s1 = self.axial_stress()
        return {"sigma1": s1, "sigma3": self.spec.sigma3, "axial_strain": self.axial_strain(),
                "friction_apparent": float(friction_apparent(s1, self.spec.sigma3))}  # fmt: skip
