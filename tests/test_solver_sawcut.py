"""The sawcut assembly in the press: geometry, blocks, isotropic stage, loading switch."""

import numpy as np
import pytest

from labquake.solver.contact._kernels import LAW_BLOCK
from labquake.solver.continuum.fem import ElasticMaterial
from labquake.solver.experiments.sawcut import (
    SawcutRun,
    SawcutSpec,
    block_material,
    sawcut_geometry,
)
from labquake.solver.integration.stages import Confinement, Loading, run_stages

MARBLE = ElasticMaterial(70e9, 0.29, 2700.0)


def _area(poly):
    x, y = np.asarray(poly).T
    return 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))


def test_geometry_halves_and_bands_fill_the_sample():
    spec = SawcutSpec()
    g = sawcut_geometry(spec)
    th = np.radians(spec.fault_angle_deg)
    assert g["fault_length"] == pytest.approx(spec.width / np.cos(th), rel=1e-14)
    band = g["band_length"] * spec.layer_thickness
    # lower continuum + lower band = the part of the rectangle below the fault
    below = _area([[0, 0], [spec.width, 0], [spec.width, g["y_right"]], [0, g["y_left"]]])
    assert _area(g["lower_polygon"]) + band == pytest.approx(below, rel=1e-12)
    assert below == pytest.approx(0.5 * spec.width * spec.height, rel=1e-12)
    # every corner inside the sample, the frontier at T below the fault
    poly = g["lower_polygon"]
    assert poly[:, 0].min() >= 0 and poly[:, 0].max() <= spec.width and poly[:, 1].min() >= 0
    b1, b0 = poly[4], poly[5]
    n, o = g["normal"], g["origin"]
    assert (b0 - o) @ n == pytest.approx(-spec.layer_thickness, rel=1e-12)
    assert (b1 - o) @ n == pytest.approx(-spec.layer_thickness, rel=1e-12)
    with pytest.raises(ValueError, match="do not fit"):
        SawcutSpec(height=2.2e-3)
    with pytest.raises(ValueError, match="fault_angle_deg"):
        SawcutSpec(fault_angle_deg=90.0)


def test_a_fault_too_shallow_to_mesh_names_its_keys_and_the_sliver():
    """At 1 deg the grain band's end is 3.5 um from the sample's side (T sin theta): the
    mesher fails there, and the error names the angle, the mesh keys and the sliver, as a
    ValueError (the commands print it without a traceback); a finer growth meshes it."""
    from labquake.solver.continuum.mesh import MeshError, graded_mesh
    from labquake.solver.scenes import load_scene

    spec = load_scene("demo", fault_angle_deg=1.0).spec()
    with pytest.raises(ValueError, match=r"fault_angle_deg = 1\.0.*mesh_growth = 1\.2.*"
                                         r"3\.49e-06 m from the sample's side") as info:
        SawcutRun(spec)
    assert isinstance(info.value, MeshError) and isinstance(info.value, RuntimeError)
    g = sawcut_geometry(spec)
    mesh = graded_mesh(g["lower_polygon"], spec.grain_size, frontier=g["frontier_edge"],
                       growth=1.1, h_max=spec.width / 10, seed=spec.seed)  # fmt: skip
    assert mesh.triangles.shape[0] > 100


def test_block_material_has_the_apparatus_stiffness_and_a_steel_pistons_lateral_expansion():
    """Plane strain, lateral stress held: ε_xx / Δσ_yy = ν (1 + ν) / E, the same for the
    block and for the steel piston it stands for, whatever the block's axial modulus."""
    for e_plane in (10e9, 40e9, 120e9):
        b = block_material(e_plane)
        assert b.youngs_modulus / (1 - b.poisson_ratio**2) == pytest.approx(e_plane, rel=1e-12)
        lateral = b.poisson_ratio * (1 + b.poisson_ratio) / b.youngs_modulus
        assert lateral == pytest.approx(0.3 * 1.3 / 200e9, rel=1e-12)
        # the sample (marble) expands more than the piston: the block friction holds it in
        assert lateral < MARBLE.poisson_ratio * (1 + MARBLE.poisson_ratio) / MARBLE.youngs_modulus
    assert block_material(20e9).poisson_ratio == pytest.approx(0.0375, abs=5e-4)
    with pytest.raises(ValueError, match="block_poisson_ratio"):
        block_material(600e9)  # stiffer than the piston allows below ν = 0.5
    with pytest.raises(ValueError, match=r"block_poisson_ratio is 0\.5"):
        block_material(40e9, poisson_ratio=0.5)
    fixed = block_material(40e9, poisson_ratio=0.25)
    assert fixed.poisson_ratio == 0.25


@pytest.fixture(scope="module")
def confined():
    """The default reduced sawcut with straight-cut layers (576 grains, 1514 triangles)
    through stage 1: the loading system's own isotropy, without the settling of rough
    surfaces (tested below)."""
    run = SawcutRun(SawcutSpec(fault_surface="flat"))
    stage = run.stages(isotropic_duration=12e-6, loading_duration=1e-6)[0]
    seen = []
    run_stages(run, [stage], 500, on_sample=lambda r, s, done, total: seen.append((done, total)))
    return run, seen


@pytest.mark.slow
def test_isotropic_stage_leaves_the_sample_stress_isotropic(confined):
    run, seen = confined
    s3 = run.spec.sigma3
    sxx, syy, sxy = run.mean_sample_stress()
    # tension positive: the mean stress of the sample is -sigma3 I within 2 %
    assert sxx == pytest.approx(-s3, rel=0.02)
    assert syy == pytest.approx(-s3, rel=0.02)
    assert abs(sxy) < 0.02 * s3
    # the stage ended on its criterion, before its maximum duration
    assert seen[-1][0] < seen[-1][1]
    assert run.plate_speed() < 1e-3 * run.spec.plate_velocity
    # the halves are in contact through their grain layers, nothing broke
    assert run.sim.broken_fraction() == 0.0 and run.sim.dropped_live == 0
    en = run.sim.energies()
    assert abs(en["residual"]) < 1e-3 * en["scale"]


@pytest.mark.slow
def test_loading_stage_drives_the_upper_plate_and_loads_the_sample(confined):
    run, _ = confined
    before = run.mean_sample_stress()
    v = run.spec.plate_velocity
    run_stages(run, [Loading(duration=4e-6, velocity=v)], 500)
    q = run.model.point_v
    assert np.allclose(q[run.plates["upper"], 1], -v) and np.allclose(q[run.plates["upper"], 0], 0)
    assert np.allclose(q[run.plates["lower"]], 0.0)
    after = run.mean_sample_stress()
    assert after[1] < before[1] - 0.05 * run.spec.sigma3  # axial stress builds up
    assert run.axial_strain() > 0
    en = run.sim.energies()
    # the layers dissipate (the driving plate's work through them is external work)
    assert en["absorbed_work"] >= 0.0
    assert abs(en["residual"]) < 1e-3 * en["scale"]
    assert isinstance(run.stages(1e-6, 1e-6)[0], Confinement)


@pytest.mark.slow
def test_plate_pressure_factor_keeps_a_wide_block_assembly_isotropic():
    """Blocks 1.5 W wide: the plates carry p = sigma3 W / W_b and the sample's sigma_yy is
    still -sigma3 (without the factor it would be 1.5 sigma3).  The overhanging blocks
    deform unevenly under the sample, and their friction on it puts sigma_xx 3.3 % above
    sigma3 (docs/continuum.md): blocks as wide as the sample are the default."""
    run = SawcutRun(SawcutSpec(block_width=3e-3, fault_surface="flat"))
    assert run.plate_pressure == pytest.approx(run.spec.sigma3 * 2 / 3, rel=1e-12)
    stage = run.stages(isotropic_duration=15e-6, loading_duration=1e-6)[0]
    run_stages(run, [stage], 500)
    s3 = run.spec.sigma3
    sxx, syy, sxy = run.mean_sample_stress()
    assert syy == pytest.approx(-s3, rel=0.02)
    assert abs(sxy) < 0.02 * s3
    assert sxx == pytest.approx(-s3, rel=0.05)


@pytest.mark.slow
def test_rough_layers_start_clear_then_settle_onto_their_asperities():
    """Grain-scale rough surfaces (paper Figure 6E): the upper half starts straight above the
    lower one, clear of it by the set gap at its closest point; in stage 1 the halves close
    by a fraction of a grain along the fault normal, crushing a few asperity bonds, on
    frictionless block contacts (they slide sideways without dragging the blocks); then
    the pistons grip and the stage ends on its own criterion, at rest, before its cap."""
    from labquake.solver.experiments.sawcut import _surface_overlap

    spec = SawcutSpec(seed=2)
    run = SawcutRun(spec)
    d, th = spec.grain_size, np.radians(spec.fault_angle_deg)
    shift = run.initial_shift
    assert shift[0] == 0.0 and 0.0 < shift[1] < 4 * d / np.cos(th)
    # clear by the default gap (2 % of a grain) where the surfaces come closest
    lower, upper = (run._tessellations[k] for k in (0, 1))
    over = _surface_overlap(lower, upper, run.geometry["fault_length"], shift[1] * np.sin(th))
    assert 0.02 * d <= shift[1] * np.cos(th) - over < 0.05 * d
    # and not clear of it everywhere if it started a hundredth of a grain lower
    lower_start = shift[1] - 0.01 * d
    over = _surface_overlap(lower, upper, run.geometry["fault_length"], lower_start * np.sin(th))
    assert lower_start * np.cos(th) - over < 0.02 * d
    t, n = run.geometry["tangent"], run.geometry["normal"]
    up0 = run.model.point_q[run.upper.points].mean(0).copy()
    lo0 = run.model.point_q[run.lower.points].mean(0).copy()
    assert run.sim.law[LAW_BLOCK, 1] == 0.0 and not run.gripped
    grips = []

    def watch(r, stage, done, total):
        grips.append((done, total, r.gripped))

    stage = run.stages(isotropic_duration=30e-6, loading_duration=1e-6)[0]
    run_stages(run, [stage], 500, on_sample=watch)
    rel = (run.model.point_q[run.upper.points].mean(0) - up0) - (
        run.model.point_q[run.lower.points].mean(0) - lo0)  # fmt: skip
    closing, sliding = -rel @ n, rel @ t
    assert 0.1 * d < closing < shift[1] * np.cos(th)  # closed, not through each other
    assert abs(sliding) < 0.5 * closing  # mostly normal: no shear on the fault
    assert 0.0 < run.sim.broken_fraction() < 0.1  # a few crushed asperities
    # frictionless while closing, gripped once closed, then at rest on the criterion
    first_grip = next(k for k, g in enumerate(grips) if g[2])
    assert first_grip > 1 and all(g[2] for g in grips[first_grip:])
    assert run.sim.law[LAW_BLOCK, 1] == spec.block_friction
    done, total, _ = grips[-1]
    assert done < total
    assert run.plate_speed() < stage.rest_speed
    # the upper plate's load is sigma3 within 1 %; the shear the pistons hold is what the
    # asperities lock in (0.8 % of sigma3 on this seed, 0.3-3.3 % on seeds 0-3)
    assert run.confinement_error() < 0.01
    assert abs(run.sample_shear()) < 0.02 * spec.sigma3
    run.start_loading()
    assert run.sim.law[LAW_BLOCK, 1] == spec.block_friction


class _SettlingRun:
    """A stand-in run whose confinement settles after 300 steps; logs what it is asked."""

    def __init__(self):
        self.sim = type("S", (), {"dt": 1e-9})()
        self.steps = 0
        self.log = []

    def begin(self, stage):
        self.log.append(("begin", stage.name))

    def advance(self, n):
        self.steps += n
        self.log.append(("advance", n))

    def confinement_error(self):
        return 0.0 if self.steps >= 300 else 1.0

    def plate_speed(self):
        return 0.0


def test_a_run_saved_after_a_stage_settled_resumes_into_the_next_stage():
    """A checkpoint is written in the callback after a chunk, before the driver sees that
    the stage has settled: resumed from it, the driver must go on to the next stage as the
    uninterrupted run did, not step the settled stage once more."""
    stages = [Confinement(max_duration=1e-6), Loading(duration=2e-7, velocity=1.0)]
    whole = _SettlingRun()
    run_stages(whole, stages, 100)
    saved = []
    first = _SettlingRun()

    def stop_when_settled(run, stage, done, total):
        if stage is stages[0] and done > 0 and stage.finished(run, done):
            saved.append((0, done, total))
            return True
        return False

    assert run_stages(first, stages, 100, on_sample=stop_when_settled) == saved[0]
    resumed = _SettlingRun()
    resumed.steps = first.steps
    run_stages(resumed, stages, 100, start=saved[0])
    assert first.log + resumed.log == whole.log
    assert ("advance", 100) in resumed.log  # the loading stage ran
