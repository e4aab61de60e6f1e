"""Absorbing layers and boundary dashpots: reflection, energy, relative velocity."""

import numpy as np
import pytest

from labquake.solver import CZMParams
from labquake.solver.continuum.fem import ElasticMaterial, add_continuum
from labquake.solver.continuum.mesh import graded_mesh
from labquake.solver.experiments.reflection import reflection_experiment
from labquake.solver.integration import _dynamics_kernels as K
from labquake.solver.integration.dynamics import Simulation
from labquake.solver.loading.absorbing import (
    absorbing_damping,
    add_absorbing_layer,
    add_boundary_dashpots,
    segments_on_line,
)
from labquake.solver.model import empty_model

MARBLE = ElasticMaterial(70e9, 0.29, 2700.0)
CZM = CZMParams(1e14, 50e6, 10e6, 2e-6, 4e-6)


def test_free_end_reflects_everything_the_measure_is_sound():
    # no layer, no dashpots: the energy comes back whole (R = 1 within the pulse's
    # dispersion), so the measured R of the other cases is not an artefact of the setup
    r = reflection_experiment(0.0, dashpots=False)
    assert r["R"] == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("wave", ["P", "S"])
def test_default_absorbing_boundary_reflects_under_5_percent(wave):
    """Default layer (one dominant wavelength thick) with dashpots behind it."""
    r = reflection_experiment(1.0, wave=wave)
    assert r["R"] <= 0.05
    # dashpots alone take a normally incident wave too
    assert reflection_experiment(0.0, wave=wave)["R"] <= 0.03
    # a layer alone without dashpots is much worse at this thickness (the free end)
    weak = reflection_experiment(1.0, wave=wave, dashpots=False)["R"]
    assert weak > 2 * r["R"]


def test_profile_rises_smoothly_from_the_entry():
    d = np.array([-1.0, 0.0, 0.25, 0.5, 1.0, 2.0])
    a = absorbing_damping(d, 1.0, 8.0, power=2.0)
    assert np.allclose(a, [8.0, 8.0, 8.0 * 0.75**2, 2.0, 0.0, 0.0])


def _block(layer=True, dashpots=True):
    mesh = graded_mesh([[0, 0], [2e-3, 0], [2e-3, 1e-3], [0, 1e-3]], 0.1e-3, frontier=None,
                       seed=2)  # fmt: skip
    model, part = add_continuum(empty_model(1e-4), mesh, MARBLE)
    v_plate = (0.3, -0.7)  # the bottom boundary moves like a plate would
    if layer:
        add_absorbing_layer(model, part.points, origin=(0, 0), inward_normal=(0, 1),
                            thickness=0.4e-3, wave_speed=MARBLE.p_wave_speed,
                            reference_velocity=v_plate)  # fmt: skip
    if dashpots:
        bottom = segments_on_line(model, part.segments, (0, 0), (0, 1), 1e-9)
        add_boundary_dashpots(model, bottom, MARBLE, reference_velocity=v_plate)
    return model, part, np.array(v_plate)


def test_absorbing_forces_act_on_the_velocity_relative_to_the_imposed_motion():
    model, _, v_plate = _block()
    model.point_v[:] = v_plate  # the whole block translates with the plate
    sim = Simulation(model, CZM, 1e-12)
    assert np.abs(sim.point_fcat[:, K.CAT_ABSORB]).max() == 0.0
    model.point_v[:] = 0.0  # at rest while the plate moves: the damping drags it along
    sim = Simulation(model, CZM, 1e-12)
    f = sim.point_fcat[:, K.CAT_ABSORB]
    assert np.all(f[model.point_alpha > 0] @ v_plate > 0)


def test_absorbed_energy_closes_the_balance():
    model, _part, _ = _block()
    model.point_vref[:] = 0.0
    # a smooth wave field (random nodal velocities would put the energy into the highest
    # modes, where Verlet's bounded energy error is largest, and test that instead)
    x, y = model.point_q.T
    model.point_v[:, 0] = np.sin(np.pi * x / 2e-3) * np.sin(np.pi * y / 1e-3)
    model.point_v[:, 1] = np.cos(np.pi * x / 2e-3) * np.sin(2 * np.pi * y / 1e-3)
    sim = Simulation(model, CZM, 1e-12)
    sim.dt = 0.5 * sim.critical_time_step()
    e0 = sim.kinetic_energy() + sim.elastic_energy()
    sim.run(4000)
    en = sim.energies()
    assert en["absorbed_work"] > 0.5 * e0  # most of it went out through the bottom
    assert abs(en["residual"]) <= 1e-4 * e0


def _demo_plate_layer(frequency):
    """The demo sawcut's own plate layer: its block material, layer thickness and block
    mesh size, a rigid plate behind, at a pulse of dominant ``frequency``."""
    from labquake.solver.experiments._common import PLATE_LAYER_R0
    from labquake.solver.experiments.sawcut import block_material
    from labquake.solver.scenes import load_scene

    s = load_scene("demo").spec()
    mat = block_material(2.0 * s.block_height * s.apparatus_stiffness / s.width,
                         s.block_poisson_ratio, s.block_density)  # fmt: skip
    layer = 0.5 * s.block_height  # the sawcut's default absorbing_thickness
    h = min(s.width / 10, s.block_height / 4)  # the sawcut's block mesh
    lam = mat.p_wave_speed / frequency
    return reflection_experiment(layer / lam, end="fixed", reflection=PLATE_LAYER_R0,
                                 material=mat, frequency=frequency,
                                 element_size=min(h, lam / 8))  # fmt: skip


def test_a_thin_layer_at_a_rigid_plate_absorbs_only_the_short_waves():
    """The demo's plate layer is half a millimetre: it is thin for the sample's ringing
    (a wavelength of ~14 mm in the block) and less thin for shorter waves, so what it sends
    back falls with frequency; a rigid plate without a layer sends back everything."""
    r = [_demo_plate_layer(f)["R"] for f in (0.2e6, 1e6, 5e6)]
    assert r[0] > r[1] + 0.2 > r[2] + 0.4
    plate_only = reflection_experiment(0.0, end="fixed")["R"]
    assert plate_only == pytest.approx(1.0, abs=0.01)


@pytest.mark.xfail(
    strict=True,
    reason="the loading system rings at 0.2-0.35 MHz, the lumped "
    "mode of the sample on the blocks' compliance; its wavelength in the block "
    "(~14 mm) is 28 times the 0.5 mm layer, which reflects 95 % of it "
    "(docs/continuum.md, 'Loading system')",
)
def test_the_demo_plate_layer_absorbs_the_frequency_the_sample_rings_at():
    assert _demo_plate_layer(0.2e6)["R"] <= 0.10
