"""Lateral membranes: geometry, strip and contact kernels vs references, pressure resultant,
energy balance, time step, containment, and equivalence with the pressure confinement."""

from types import SimpleNamespace

import numpy as np
import pytest

from labquake.solver import load_scene
from labquake.solver.contact.history import LAW_MEMBRANE
from labquake.solver.contact.reference import contact_forces_reference, strip_forces_reference
from labquake.solver.drivers.simulate import run_triaxial
from labquake.solver.experiments.triaxial import TriaxialRun
from labquake.solver.integration import _dynamics_kernels as K
from labquake.solver.integration.dynamics import TimeStepError
from labquake.solver.model import KIND_MEMBRANE, KIND_PLATE

D = 720e-6


def tiny(**kw):
    base = dict(
        width=6 * D, height=12 * D, isotropic_duration=40e-6, history_interval=1e-6,
        confinement="membrane",
    )  # fmt: skip
    base.update(kw)
    return load_scene("triaxial-small", **base)


def test_membranes_are_chains_attached_to_the_plates_with_grains_on_their_contact_side():
    run = TriaxialRun(tiny(sigma3=40e6))
    m, mem, s = run.model, run.membranes, run.scene
    assert mem is not None and set(m.body_kind[list(mem.bodies)]) == {KIND_MEMBRANE}
    v = m.vertex_positions()
    for body, chain, x in zip(mem.bodies, (mem.left_chain, mem.right_chain), (0.0, s.width),
                              strict=True):  # fmt: skip
        segs = np.flatnonzero(m.seg_body == body)
        assert segs.size == round(s.height / (s.grain_size / s.membrane_resolution))
        np.testing.assert_allclose(v[chain, 0], x, atol=1e-15)
        assert np.all(np.diff(v[chain, 1]) > 0)  # bottom to top
        # ends on the plates (rigid vertices), interior vertices deformable points
        assert m.vert_point[chain[0]] < 0 and m.vert_body[chain[0]] == run.bottom
        assert m.vert_point[chain[-1]] < 0 and m.vert_body[chain[-1]] == run.top
        assert np.all(m.vert_point[chain[1:-1]] >= 0)
        # open contour, and the right-hand normal of every segment points into the sample
        assert (m.seg_next[segs] == -1).sum() == 1 and (m.seg_prev[segs] == -1).sum() == 1
        e = v[m.seg_b[segs]] - v[m.seg_a[segs]]
        normal_x = e[:, 1] / np.hypot(*e.T)
        assert np.all(normal_x * (0.5 * s.width - x) > 0)
        # lumped mass: rho h l per interior point; total = rho h (H - l)
        length = s.height / segs.size
        mass = 1 / m.point_invm[m.vert_point[chain[1:-1]]]
        np.testing.assert_allclose(
            mass, s.membrane_density * s.membrane_thickness * length, rtol=1e-12
        )
    assert {int(k) for k in m.body_kind} == {0, KIND_PLATE, KIND_MEMBRANE}


def _perturbed_membrane_state(seed=4):
    """A membrane sample with grains and membrane points displaced and moving, tangential
    gaps set so that some membrane contacts slide and some stick."""
    run = TriaxialRun(tiny(sigma3=40e6))
    m, sim = run.model, run.sim
    rng = np.random.default_rng(seed)
    g = m.n_grains
    m.body_q[:g, :2] += rng.normal(0, 0.3e-6, (g, 2))
    m.body_q[:g, 2] += rng.normal(0, 0.3e-6 / D, g)
    m.body_v[:g] = rng.normal(0, 0.05, (g, 3)) * [1, 1, 1 / D]
    # membrane points pushed into the sample by up to 2 um, moving
    side = np.sign(0.5 * run.scene.width - m.point_q[:, 0])
    m.point_q[:, 0] += side * rng.uniform(0.0, 2e-6, m.n_points)
    m.point_q[:, 1] += rng.normal(0, 0.3e-6, m.n_points)
    m.point_v[:] = rng.normal(0, 0.05, m.point_v.shape)
    # one evaluation settles the segment walks (nodes that started at a segment end), so
    # that the reference, which does not walk, sees the same segments
    sim._forces()
    c = sim.contacts
    c.dt[: c.n] += rng.normal(0, 0.3e-6, c.n)
    return run


def test_contact_kernel_with_deformable_segments_matches_the_reference():
    run = _perturbed_membrane_state()
    m, sim = run.model, run.sim
    c = sim.contacts
    snap = {f: getattr(c, f)[: c.n].copy() for f in ("dt", "t", "damage", "dmax", "slip",
                                                        "lost", "seg")}  # fmt: skip
    hist = SimpleNamespace(n=c.n, node=c.node, w=c.w, law=c.law, **snap)
    exp_b, exp_p = contact_forces_reference(
        m, hist, run.scene.czm, sim.law[1, 0], sim.law[1, 1],
        membrane=(sim.law[LAW_MEMBRANE, 0], sim.law[LAW_MEMBRANE, 1]),
    )  # fmt: skip
    sim._forces()
    np.testing.assert_array_equal(c.seg[: c.n], snap["seg"])  # no walk: same segments
    got_b = sim.body_fcat[:, K.CAT_CONTACT] + sim.body_fcat[:, K.CAT_DAMPING]
    got_p = sim.point_fcat[:, K.CAT_CONTACT] + sim.point_fcat[:, K.CAT_DAMPING]
    scale = max(np.abs(exp_b).max(), np.abs(exp_p).max())
    np.testing.assert_allclose(got_b, exp_b, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(got_p, exp_p, rtol=0, atol=1e-12 * scale)
    # the state exercised both directions and both friction regimes of membrane contacts
    n = c.n
    mem = (c.law[:n] == LAW_MEMBRANE) & (c.pn[:n] > 0)
    node_on_membrane = m.body_kind[m.node_body[c.node[:n]]] == KIND_MEMBRANE
    assert (mem & node_on_membrane).sum() > 20 and (mem & ~node_on_membrane).sum() > 20
    sliding = np.isclose(np.abs(c.pt[:n]), sim.law[LAW_MEMBRANE, 1] * c.pn[:n], rtol=1e-12)
    assert (mem & sliding).sum() > 5 and (mem & ~sliding).sum() > 5
    assert np.abs(exp_p).max() > 1e3  # membrane points carry real forces [N/m]


def test_strip_kernel_matches_the_reference():
    run = _perturbed_membrane_state(seed=7)
    m, sim = run.model, run.sim
    m.point_q[:, 1] += np.random.default_rng(1).normal(0, 20e-6, m.n_points)  # stretch
    exp_b, exp_p, energy = strip_forces_reference(m)
    sim._forces()
    got_p = sim.point_fcat[:, K.CAT_STRIP]
    got_b = sim.body_fcat[:, K.CAT_STRIP]
    scale = np.abs(exp_p).max()
    assert scale > 1.0
    np.testing.assert_allclose(got_p, exp_p, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(got_b, exp_b, rtol=0, atol=1e-12 * scale)
    assert sim.energies()["membrane_strain_energy"] == pytest.approx(energy, rel=1e-12)
    # the strip forces on the plates are those of the end segments only
    assert np.abs(got_b[: m.n_grains]).max() == 0.0


def test_a_strip_squeezed_to_zero_length_gives_nan_not_a_division_error():
    """A strip spring whose two ends meet has no direction: NaN forces on its two ends
    (numpy's error model, as on the CUDA target), which the drivers' next record reports
    as a blown-up run, instead of a ZeroDivisionError from inside the force pass; the
    other springs' forces stay finite."""
    run = _perturbed_membrane_state(seed=7)
    m, sim = run.model, run.sim
    k = m.spring_a.shape[0] // 2
    va, vb = m.spring_a[k], m.spring_b[k]
    p = m.vert_point[vb]  # (a deformable point; va is a body's vertex)
    assert p >= 0
    sim._update_points()
    m.point_q[p] = sim.vert_pos[va]
    sim._update_points()
    sim._forces()
    strip = sim.point_fcat[:, K.CAT_STRIP]
    assert np.isnan(strip[p]).all()
    assert np.isnan(sim.body_fcat[m.vert_body[va], K.CAT_STRIP]).all()
    assert np.isfinite(np.delete(strip, p, axis=0)).all()
    # (its strain energy, E h (l - l0)^2 / (2 l0), is finite at l = 0)
    assert np.isfinite(sim.energies()["membrane_strain_energy"])


def test_membrane_pressure_resultant_is_sigma3_times_height_on_each_side():
    run = TriaxialRun(tiny(sigma3=40e6))
    sim, m = run.sim, run.model
    sim._forces()
    f_pts = sim.point_fcat[:, K.CAT_EXTERNAL]
    f_plates = sim.body_fcat[[run.bottom, run.top], K.CAT_EXTERNAL, 0]
    left = m.point_q[:, 0] < 0.5 * run.scene.width
    h = run.scene.height
    # the half-segments next to the plates load the plates (their membrane ends)
    length = h / (m.spring_a.size // 2)
    assert f_pts[left, 0].sum() == pytest.approx(40e6 * (h - length), rel=1e-12)
    assert f_pts[~left, 0].sum() == pytest.approx(-40e6 * (h - length), rel=1e-12)
    assert np.abs(f_pts[:, 1]).max() < 1e-9 * 40e6 * length
    assert np.abs(f_plates).max() < 1e-9 * 40e6 * length  # left and right ends cancel
    assert np.abs(sim.body_fcat[: m.n_grains, K.CAT_EXTERNAL]).max() == 0.0  # not on grains


@pytest.mark.slow
def test_energy_balance_closes_with_membranes_in_a_fragmenting_run():
    # fast plate: fragments hit the membranes, which stretch into the cracks
    run, rec, _ = run_triaxial(
        tiny(sigma3=5e6, plate_velocity=20.0, axial_strain_max=0.05), progress=False
    )
    ext = np.array(rec["external_work"])
    res = np.abs(np.array(rec["energy_residual"]))
    assert rec["broken_fraction"][-1] > 0.1
    assert rec["membrane_friction_work"][-1] > 0.0  # Coulomb dissipation, never negative
    assert np.min(rec["membrane_friction_work"]) >= -1e-6 * ext[-1]
    assert rec["membrane_strain_energy"][-1] > 0.0
    assert res.max() <= 0.01 * np.abs(ext).max()
    assert run.sim.dropped_live == 0 and run.sim.stuck_walks == 0
    # the membranes wrap the ejected fragments (they fold, so no containment check here)
    x = run.model.point_q[:, 0]
    assert x.min() < -0.5 * D and x.max() > run.scene.width + 0.5 * D


def _outside_distance(points, poly):
    """0 for points inside the closed polygon (even-odd rule), else the distance to it."""
    a = poly
    b = np.roll(poly, -1, axis=0)
    px, py = points[:, None, 0], points[:, None, 1]
    crosses = ((a[:, 1] > py) != (b[:, 1] > py)) & (
        px < a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1] + 1e-300)
    )
    inside = crosses.sum(axis=1) % 2 == 1
    e = b - a
    t = np.clip(((px - a[:, 0]) * e[:, 0] + (py - a[:, 1]) * e[:, 1]) / (e**2).sum(1), 0, 1)
    dist = np.hypot(px - a[:, 0] - t * e[:, 0], py - a[:, 1] - t * e[:, 1]).min(axis=1)
    return np.where(inside, 0.0, dist)


def _assert_contained(run, tol):
    """No grain vertex between the plates outside the region closed by the membranes (by
    more than ``tol`` d): grain corners did not pass through a membrane.  A corner is not a
    contact node: it can poke into a membrane segment between two membrane nodes until
    the grain's faces meet them, at most ~(l/2) cot(corner angle / 2), ~0.05 d for 120
    degree corners and l = d/3."""
    v = run.sim.vert_pos
    m = run.model
    grain_v = v[(m.vert_point < 0) & (m.vert_body < m.n_grains)]
    q = m.body_q
    y_bot = q[run.bottom, 1] + run.plate_half
    y_top = q[run.top, 1] - run.plate_half
    grain_v = grain_v[(grain_v[:, 1] > y_bot) & (grain_v[:, 1] < y_top)]
    left, right = v[run.membranes.left_chain], v[run.membranes.right_chain]
    for chain in (left, right):
        assert np.all(np.diff(chain[:, 1]) > 0)  # no fold: the even-odd test is valid
    poly = np.vstack([left, right[::-1]])  # closed along the plates by the chain ends
    assert _outside_distance(grain_v, poly).max() < tol * run.scene.grain_size


@pytest.mark.slow
def test_grains_stay_inside_the_membranes_at_190_mpa():
    # the membrane's penalty (k/2) and this tolerance were sized against the shared
    # weighting's interface; per side (twice as stiff and strong) a grain corner pokes
    # 0.08 d through at 190 MPa (docs/solver.md, known limits)
    scene = tiny(sigma3=190e6, axial_strain_max=0.02, czm_weighting="shared")
    run, rec, _ = run_triaxial(scene, progress=False)
    _assert_contained(run, tol=0.05)
    c = run.sim.contacts
    mem = c.law[: c.n] == LAW_MEMBRANE
    # membrane-grain overlap: sigma3 / k_m nominally, a few times that at grain corners
    assert np.max(-c.dn[: c.n][mem]) < 10 * 190e6 / (run.scene.membrane_penalty * run.scene.k)
    assert max(rec["sigma1"]) > 2 * 190e6
    res = abs(rec["energy_residual"][-1])
    assert res <= 0.01 * rec["external_work"][-1]


@pytest.mark.slow
def test_critical_step_includes_the_membrane():
    heavy = TriaxialRun(tiny(sigma3=40e6, confinement="pressure")).sim.critical_time_step()
    light_scene = tiny(sigma3=40e6, membrane_density=11.0, time_step=1e-9)
    dt_light = TriaxialRun(light_scene).sim.critical_time_step()
    # membrane points 200x lighter than the default set the step (their stiffness term;
    # the grains' bound is set by their damping, which scales as 1/sqrt(mass) only; per side
    # the grains' own bound is sqrt(2) lower, closer to the membrane's: 0.79 of it)
    assert dt_light < 0.85 * heavy
    with pytest.raises(TimeStepError, match="critical step"):
        TriaxialRun(tiny(sigma3=40e6, membrane_density=11.0, time_step=1.05 * dt_light))
    # undamped, at the bound and at half of it: bounded error, no exponential growth
    residual = []
    for fraction in (1.0, 0.5):
        sim = TriaxialRun(light_scene).sim
        sim.global_damping = 0.0
        sim.law[1:, 2] = 0.0
        sim.law[0, 6] = 0.0
        sim.dt = fraction * dt_light
        sim.run(round(3000 / fraction))
        e = sim.energies()
        residual.append(abs(e["residual"]) / e["external_work"])
    assert residual[0] < 0.1 and residual[1] < 0.03


def _isotropic_then_elastic(confinement, sigma3):
    """Isotropic stage then axial loading to 0.1 %: (run, σ1/σ3 at the end of the isotropic
    stage, axial compaction, grain-skin area strain, modulus from ε1 = 0.02-0.1 %)."""
    scene = load_scene(
        "triaxial-small", width=12 * D, height=24 * D, isotropic_duration=40e-6,
        sigma3=sigma3, confinement=confinement, axial_strain_max=0.001,
    )  # fmt: skip
    run = TriaxialRun(scene)
    chunk = 50
    for _ in range(round(scene.isotropic_duration / scene.time_step) // chunk):
        run.advance(chunk)
    ratio = run.sigma1() / sigma3
    axial = 1 - run.plate_gap() / scene.height
    lateral = 1 - run.enclosed_area(run.skin_chains) / run.plate_gap() / scene.width
    overlap = (run.enclosed_area(run.skin_chains) - run.enclosed_area()) / (2 * run.plate_gap())
    run.start_axial()
    eps, q = [], []
    while run.strains()[0] < 0.001:
        run.advance(chunk)
        eps.append(run.strains()[0])
        q.append(run.sigma1() - sigma3)
    eps, q = np.array(eps), np.array(q)
    sel = eps > 0.0002
    modulus = np.polyfit(eps[sel], q[sel], 1)[0]
    return run, ratio, axial, lateral, overlap, modulus


@pytest.mark.slow
def test_membrane_and_pressure_give_the_same_isotropic_state_and_initial_modulus():
    # ~290 grains, sigma3 = 40 MPa, elastic range only
    p = _isotropic_then_elastic("pressure", 40e6)
    m = _isotropic_then_elastic("membrane", 40e6)
    for r in (p, m):
        assert r[1] == pytest.approx(1.0, abs=0.02)  # sigma1 = sigma3 (isotropic tolerance)
    # the membrane's own stiffness, E_m h / H ~ 1e4 Pa per side, is 1e-6 of the sample's:
    # the compaction under sigma3 must agree to the 2 % to which sigma1 matched sigma3
    assert m[2] == pytest.approx(p[2], rel=0.02)
    assert m[3] == pytest.approx(p[3], rel=0.02)
    # the membrane sits inside the skin by its contact overlap sigma3 / k_m (two-sided) on
    # a flat skin; where it bends around the skin's kinks it sinks a little deeper
    k_m = m[0].scene.membrane_penalty * m[0].scene.k
    assert 1.0 < m[4] / (40e6 / k_m) < 1.3
    # friction cannot act through a membrane 1e-6 as stiff as the sample: same modulus, to
    # the 1 % of the fit's scatter (dynamic loading noise at 0.02-0.1 % strain)
    assert m[5] == pytest.approx(p[5], rel=0.01)
    assert 60e9 < p[5] < 90e9  # the marble's (76 GPa plane strain), not a degenerate one


def _pressure_forces_reference(model, press_seg, press_p):
    """Slow follower pressure with the folded-segment weight (see ``pressure_forces``)."""
    v = model.vertex_positions()
    body_f = np.zeros((model.n_bodies, 3))
    point_f = np.zeros((model.n_points, 2))
    for s, p in zip(press_seg, press_p, strict=True):
        a, b = model.seg_a[s], model.seg_b[s]
        e = v[b] - v[a]
        w = 1.0
        if model.vert_point[a] >= 0 or model.vert_point[b] >= 0:
            prev, nxt = model.seg_prev[s], model.seg_next[s]
            c = v[model.seg_b[nxt] if nxt >= 0 else b] - v[model.seg_a[prev] if prev >= 0 else a]
            cos = e @ c / (np.linalg.norm(e) * np.linalg.norm(c))
            w = np.clip(1.0 + cos / K.PRESSURE_RAMP, 0.0, 1.0)
        f = 0.5 * w * p * np.array([-e[1], e[0]])
        for vert in (a, b):
            if model.vert_point[vert] >= 0:
                point_f[model.vert_point[vert]] += f
            else:
                body = model.vert_body[vert]
                r = v[vert] - model.body_q[body, :2]
                body_f[body] += [f[0], f[1], r[0] * f[1] - r[1] * f[0]]
    return body_f, point_f


def _z_fold(model, chain, k, depth, ramp=False):
    """Fold the membrane chain at vertex ``k``: vertices k, k+1 pushed out by ``depth`` and
    k+1 moved back past k, so that segment (k, k+1) runs against its neighbours."""
    q = model.point_q
    pk, pk1 = model.vert_point[chain[k]], model.vert_point[chain[k + 1]]
    step = q[pk1, 1] - q[pk, 1]
    q[pk, 0] += depth
    q[pk1, 0] += 2 * depth
    # ramp: the segment turned 93 degrees from its chord (half way down the weight ramp)
    q[pk1, 1] = q[pk, 1] - (0.05 * depth if ramp else 0.6 * step)


@pytest.mark.parametrize("ramp", [False, True])
def test_pressure_kernel_matches_the_reference_and_unloads_a_folded_back_segment(ramp):
    run = _perturbed_membrane_state(seed=3)
    m, sim = run.model, run.sim
    chain = run.membranes.right_chain
    _z_fold(m, chain, 20, 60e-6, ramp=ramp)
    exp_b, exp_p = _pressure_forces_reference(m, sim.press_seg, sim.press_p)
    sim._forces()
    got_b, got_p = sim.body_fcat[:, K.CAT_EXTERNAL], sim.point_fcat[:, K.CAT_EXTERNAL]
    scale = np.abs(exp_p).max()
    np.testing.assert_allclose(got_p, exp_p, rtol=0, atol=1e-12 * scale)
    np.testing.assert_allclose(got_b, exp_b, rtol=0, atol=1e-12 * scale)
    # the folded segment's own load: its two vertices get only their other segment's
    v = m.vertex_positions()
    pk, pk1 = m.vert_point[chain[20]], m.vert_point[chain[21]]
    sigma3 = run.scene.sigma3

    def half_load(a, b):  # σ3 on the outer face of segment (a, b) of the chain, per vertex
        e = v[chain[b]] - v[chain[a]]  # chain runs bottom to top, segments top to bottom
        return 0.5 * sigma3 * np.array([-e[1], e[0]])

    full = half_load(19, 20) + half_load(20, 21)
    if ramp:  # partly unloaded: strictly between none and all of its own load
        frac = (
            (got_p[pk] - half_load(19, 20))
            @ half_load(20, 21)
            / (half_load(20, 21) @ half_load(20, 21))
        )
        assert 0.05 < frac < 0.95
    else:
        np.testing.assert_allclose(got_p[pk], half_load(19, 20), rtol=1e-12, atol=1e-9 * scale)
        np.testing.assert_allclose(got_p[pk1], half_load(21, 22), rtol=1e-12, atol=1e-9 * scale)
        assert np.abs(got_p[pk] - full).max() > 0.1 * scale
    # every other membrane point keeps the full pressure of its two segments
    others = [i for i in range(1, chain.size - 1) if i not in (20, 21)]
    for i in others:
        p = m.vert_point[chain[i]]
        np.testing.assert_allclose(
            got_p[p], half_load(i - 1, i) + half_load(i, i + 1), rtol=0, atol=1e-12 * scale
        )
