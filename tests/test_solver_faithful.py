"""The paper's grain scale (the bundled ``shear-faithful`` scene), shortened.

The scene is the paper's S/M fault layer (10 µm grains, 20 per 200 µm layer, Table 2's law
unscaled, the S45's 0.04 m/s) on a periodic direct-shear fault.  Its full run (1 ms, about
two hours on one core; docs/fault.md, "The paper's grain scale") is not a test; this one
runs a 0.1 mm period on a coarser far-field mesh through the normal loading and the first
12 µs of shear, and checks what that stretch must show: an initial state without shear and
a fault that loads elastically instead of creeping.
"""

import numpy as np
import pytest

from labquake.data_schema import open_run
from labquake.solver.drivers.fault import run_fault
from labquake.solver.scenes import load_scene

SHORT = dict(length=0.1e-3, mesh_h_max=50e-6, isotropic_duration=20e-6, t_end=32e-6)


def test_the_faithful_scene_is_the_papers_layer_and_law():
    s = load_scene("shear-faithful")
    assert s.grain_size == 10e-6 and s.layer_thickness / s.grain_size == pytest.approx(20)
    # Table 2, unscaled (k, delta_res, delta_loss are the paper's at d = 10 um)
    assert (s.k, s.p_lim, s.p_res) == (3.92e15, 50e6, 10e6)
    assert (s.delta_res, s.delta_loss, s.gamma) == (0.2e-6, 0.4e-6, 0.3)
    assert s.plate_velocity == 0.04  # the S45's loading point
    assert s.t_end - s.isotropic_duration >= 1e-3  # at least 1 ms of sliding


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    scene = load_scene("shear-faithful", **SHORT)
    path = run_fault(scene, tmp_path_factory.mktemp("faithful") / "run.nc", progress=False)
    return scene, path


def _locked_stiffness(scene):
    """Shear stiffness per fault area of the stack with the fault locked [Pa/m]: the
    blocks (``shear_stiffness``) in series with the two marble samples and the two grain
    layers, the layers counted at the marble's shear modulus."""
    g = scene.youngs_modulus / (2 * (1 + scene.poisson_ratio))
    return 1.0 / (1.0 / scene.shear_stiffness + 2 * scene.sample_thickness / g
                  + 2 * scene.layer_thickness / g)  # fmt: skip


@pytest.mark.slow
def test_the_normal_loading_leaves_the_fault_without_shear(short_run):
    """The paper's fault starts at friction ≈ 0 (its Figure 11A): at the start of the
    shear, |τ| ≤ 1 % of σn on the plate and the fault friction (Eq. 6) within ±0.02 of 0,
    with σn within 1 % of its target."""
    scene, path = short_run
    h = open_run(path, group="history")
    first = int(np.argmax(h.stage.values >= 1))
    tau = float(h.shear_stress_applied.values[first])
    sig = float(h.normal_stress_applied.values[first])
    assert abs(sig - scene.normal_stress) <= 0.01 * scene.normal_stress
    assert abs(tau) <= 0.01 * sig
    assert abs(float(h.friction_fault.values[first])) <= 0.02


@pytest.mark.slow
def test_the_fault_loads_elastically_at_the_papers_grain_size(short_run):
    """Over the first 12 µs of shear the plate's shear stress rises with its travel at
    ≥ 80 % of the locked stack's stiffness (the fault takes ≤ 20 % of the travel as slip;
    measured 94 %), no faster than the locked stack, and no station slips above 5 V."""
    scene, path = short_run
    h = open_run(path, group="history")
    loading = h.stage.values >= 1
    u = h.load_point_displacement.values[loading]
    tau = h.shear_stress_applied.values[loading]
    slope = np.polyfit(u, tau, 1)[0]
    k = _locked_stiffness(scene)
    assert 0.8 * k <= slope <= 1.02 * k
    ds = open_run(path)
    t0 = float(h.time.values[loading][0])
    v = ds.slip_rate.values[ds.time.values >= t0]
    assert np.isfinite(v).all() and v.max() < 5 * scene.plate_velocity
