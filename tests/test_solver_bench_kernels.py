"""The benchmarks' reference kernels compute what they claim to (their speed is measured in
benchmarks/, never here)."""

import numpy as np

from labquake.solver._bench_kernels import segment_springs
from labquake.solver.contact.czm import CZMParams
from labquake.solver.dynamics import Simulation
from labquake.solver.grains.tessellation import generate_tessellation
from labquake.solver.model import build_model


def _loaded_assembly():
    d = 100e-6
    model = build_model(generate_tessellation(8 * d, 6 * d, d, seed=3), 2700.0, plates=False)
    sim = Simulation(model, CZMParams(3.92e15 * 0.1, 50e6, 10e6, 2e-6, 4e-6), 1e-12)
    rng = np.random.default_rng(4)
    model.body_q[:, :2] += rng.normal(scale=0.5e-6, size=(model.n_bodies, 2))
    model.body_q[:, 2] += rng.normal(scale=2e-3, size=model.n_bodies)
    sim._update_points()
    return model, sim


def test_the_node_to_segment_floor_is_a_linear_spring_along_each_segment_normal():
    """Node side -k w g n (g the signed distance to the segment's line, n its right-hand
    normal, computed here with numpy); segment side -f split by the lever rule plus the couple
    that balances the moment, solved here from the moment balance of each contact."""
    model, sim = _loaded_assembly()
    c = sim.contacts
    n = c.n
    k = 2.0e14
    node_f = np.full_like(sim.node_f, np.nan)  # zeroed by the kernel
    vert_f = np.full_like(sim.vert_f, np.nan)
    segment_springs(2, k, sim.node_pos, sim.vert_pos, model.seg_a, model.seg_b, c.node, c.seg,
                    c.shift, c.w, n, node_f, vert_f)  # fmt: skip

    p = sim.node_pos[c.node[:n]] + np.stack([c.shift[:n], np.zeros(n)], axis=1)
    a = model.seg_a[c.seg[:n]]
    b = model.seg_b[c.seg[:n]]
    pa, pb = sim.vert_pos[a], sim.vert_pos[b]
    e = pb - pa
    length = np.hypot(e[:, 0], e[:, 1])
    normal = np.stack([e[:, 1], -e[:, 0]], axis=1) / length[:, None]
    g = np.einsum("ij,ij->i", p - pa, normal)
    assert np.abs(g).max() > 1e-7  # the perturbation loads the springs
    f = (-k * c.w[:n] * g)[:, None] * normal
    ref_node = np.zeros((sim.node_pos.shape[0], 2))
    np.add.at(ref_node, c.node[:n], f)
    scale = np.abs(f).max()
    np.testing.assert_allclose(node_f[:, :2], ref_node, rtol=0, atol=1e-12 * scale)

    # the segment side: -(1 - t) f and -t f, plus a couple +-c e_perp with c from the moment
    # balance (the moments of the vertex forces about the node's foot equal -(p - q) x f)
    t = np.einsum("ij,ij->i", p - pa, e) / length**2
    q = pa + t[:, None] * e
    cross = lambda u, v: u[:, 0] * v[:, 1] - u[:, 1] * v[:, 0]  # noqa: E731
    perp = np.stack([e[:, 1], -e[:, 0]], axis=1)  # couple direction on a (opposite on b)
    # moment about q of  c perp at a and -c perp at b  is  c (a - b) x perp = -c e x perp
    c_couple = -cross(p - q, f) / -cross(e, perp)
    ref_vert = np.zeros((sim.vert_pos.shape[0], 2))
    np.add.at(ref_vert, a, -(1 - t)[:, None] * f + c_couple[:, None] * perp)
    np.add.at(ref_vert, b, -t[:, None] * f - c_couple[:, None] * perp)
    np.testing.assert_allclose(vert_f[:, :2], ref_vert, rtol=0, atol=1e-12 * scale)

    # every contact balanced: no net force, no net moment about the origin
    x_all = np.concatenate([sim.node_pos, sim.vert_pos])
    f_all = np.concatenate([node_f[:, :2], vert_f[:, :2]])
    assert np.abs(f_all.sum(axis=0)).max() < 1e-11 * scale * n
    moment = cross(x_all, f_all).sum()
    assert abs(moment) < 1e-11 * scale * n * np.abs(x_all).max()
