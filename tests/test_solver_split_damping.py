"""Split damping (``Simulation(damping="split")``): the contact dashpots integrated exactly,
contact after contact, after the velocity-Verlet step (solver/_damping_kernels.py).

The pass is checked against a slow reference that derives each dashpot's kinematic row
from the contact's relative velocity as the explicit kernel defines it (node velocity
minus the segment's material velocity at the node, with the segment's rotation rate), by
probing the owners' degrees of freedom one at a time; the kernel builds the same row from
the map that sends a force to the vertices.  Their agreement is the virtual-power identity
between the two, and with it the pass conserves momentum, dissipates exactly the kinetic
energy it books, and decays an isolated contact's relative velocity as exp(-c a h).
"""

import math

import numpy as np
import pytest
import xarray as xr

from labquake.solver import load_scene, resume, simulate
from labquake.solver.contact.czm import CZMParams
from labquake.solver.experiments.sawcut import SawcutRun
from labquake.solver.grains.tessellation import generate_tessellation
from labquake.solver.integration._damping_kernels import damp_contacts, psi
from labquake.solver.integration._dynamics_kernels import W_BOUNDARY, W_DAMPING
from labquake.solver.integration.dynamics import Simulation, TimeStepError
from labquake.solver.model import build_model


def _assembly():
    """Bonded grains, perturbed and moving: loaded, damaged and broken bonds."""
    d = 100e-6
    model = build_model(generate_tessellation(14 * d, 10 * d, d, seed=5), 2700.0, plates=False)
    czm = CZMParams(3.92e15 * 10e-6 / d, 50e6, 10e6, 0.2e-6 * d / 10e-6, 0.4e-6 * d / 10e-6)
    sim = Simulation(model, czm, 1e-12, damping="split")
    rng = np.random.default_rng(11)
    model.body_q[:, :2] += rng.normal(scale=2 * czm.delta_res, size=(model.n_bodies, 2))
    model.body_v[:, :2] = rng.normal(scale=1.0, size=(model.n_bodies, 2))
    model.body_v[:, 2] = rng.normal(scale=1.0 / d, size=model.n_bodies)
    sim._update_points()
    sim._forces()  # the kernel writes the dashpots at this state
    return model, sim


def _small_sawcut():
    """The demo at 100 um grains: grains, their ties to two continua, block contacts."""
    scene = load_scene("demo", grain_size=100e-6, fault_surface="flat")
    run = SawcutRun(scene.spec(), time_step=None)
    run.sim.damping = "split"
    rng = np.random.default_rng(3)
    m = run.sim.model
    m.body_v[:, :2] += rng.normal(scale=0.5, size=(m.n_bodies, 2))
    m.point_v[:] += rng.normal(scale=0.5, size=m.point_v.shape)
    run.sim._update_points()
    run.sim._forces()
    return run


def _args(sim, body_v, point_v, work, n=None, c_damp=None, n_jobs=0):
    m = sim.model
    c = sim.contacts
    invm2 = np.repeat(m.point_invm[:, None], 2, axis=1)
    invm2[sim.point_hold] = 0.0
    point_group, group_invm, node_body, body_rigid = sim._group_damping()
    return (
        sim.dt, sim._c_damp if c_damp is None else c_damp, c.node, c.body, c.seg, c.t,
        c.shift, c.n if n is None else n, node_body, body_rigid, sim.node_va, sim.node_vb,
        m.node_xi, sim.node_pos, m.seg_a, m.seg_b, m.vert_body, m.vert_point, sim.vert_pos,
        m.body_q, body_v, m.body_invm, point_v, invm2, point_group, sim.group_ptr,
        sim.group_points, group_invm, work, n_jobs,
    )  # fmt: skip


def _reference(sim, body_v, point_v, n, c_damp=None):
    """The pass in Python, each dashpot's row probed from the relative velocity."""
    m = sim.model
    c = sim.contacts
    cd = sim._c_damp if c_damp is None else c_damp
    invm2 = np.repeat(m.point_invm[:, None], 2, axis=1)
    invm2[sim.point_hold] = 0.0
    # the groups' inverse masses from the points' (not from the solver's arrays)
    point_group = np.full(m.n_points, -1)
    group_invm = np.zeros((len(sim.groups), 2))
    for g, pts in enumerate(sim.groups):
        point_group[pts] = g
        free = ~sim.point_hold[pts].any(axis=0)
        group_invm[g] = np.where(free, 1.0 / np.sum(1.0 / m.point_invm[pts]), 0.0)
    body_v = body_v.copy()
    point_v = point_v.copy()
    xv = sim.vert_pos
    dissipated = 0.0
    boundary = 0.0

    def vertex_velocity(v, dof):
        """Velocity of vertex v from one owner degree of freedom (kind, index, d) at 1."""
        kind, idx, d = dof
        p = m.vert_point[v]
        if p >= 0:
            owner = ("group", point_group[p]) if point_group[p] >= 0 else ("point", p)
            if (kind, idx) != owner:
                return np.zeros(2)
            return np.eye(2)[d]
        b = m.vert_body[v]
        if (kind, idx) != ("body", b):
            return np.zeros(2)
        if d < 2:
            return np.eye(2)[d]
        r = xv[v] - m.body_q[b, :2]
        return np.array([-r[1], r[0]])

    def owner_dofs(v):
        p = m.vert_point[v]
        if p >= 0:
            if point_group[p] >= 0:
                return [("group", point_group[p], d) for d in range(2)]
            return [("point", p, d) for d in range(2)]
        return [("body", m.vert_body[v], d) for d in range(3)]

    def invm(dof):
        kind, idx, d = dof
        return {"body": lambda: m.body_invm[idx, d], "point": lambda: invm2[idx, d],
                "group": lambda: group_invm[idx, d]}[kind]()  # fmt: skip

    def velocity(dof):
        kind, idx, d = dof
        if kind == "body":
            return body_v[idx, d]
        if kind == "point":
            return point_v[idx, d]
        return point_v[sim.groups[idx][0], d]

    def kick(dof, dv):
        kind, idx, d = dof
        if kind == "body":
            body_v[idx, d] += dv
        elif kind == "point":
            point_v[idx, d] += dv
        else:
            point_v[sim.groups[idx], d] += dv

    for i in range(n):  # (the pass's order)
        if cd[i, 0] == 0.0 and cd[i, 1] == 0.0:
            continue
        node, j = c.node[i], c.seg[i]
        tc = min(max(c.t[i], 0.0), 1.0)
        xi = m.node_xi[node]
        va, vb, a, b = sim.node_va[node], sim.node_vb[node], m.seg_a[j], m.seg_b[j]
        e = xv[b] - xv[a]
        p = sim.node_pos[node] + np.array([c.shift[i], 0.0])
        r = p - (xv[a] + tc * e)
        normal = cd[i, 2:4]
        dofs = list(dict.fromkeys(owner_dofs(va) + owner_dofs(vb) + owner_dofs(a)
                                  + owner_dofs(b)))  # fmt: skip
        for direction, u in enumerate((normal, np.array([-normal[1], normal[0]]))):
            coef = cd[i, direction]
            if coef == 0.0:
                continue

            def relative(dof, u=u, va=va, vb=vb, a=a, b=b, xi=xi, e=e, tc=tc, r=r):
                vn = (1 - xi) * vertex_velocity(va, dof) + xi * vertex_velocity(vb, dof)
                wa, wb = vertex_velocity(a, dof), vertex_velocity(b, dof)
                om = (e[0] * (wb - wa)[1] - e[1] * (wb - wa)[0]) / (e @ e)
                vs = (1 - tc) * wa + tc * wb + om * np.array([-r[1], r[0]])
                return (vn - vs) @ u

            row = np.array([relative(dof) for dof in dofs])
            im = np.array([invm(dof) for dof in dofs])
            vel = np.array([velocity(dof) for dof in dofs])
            vu = row @ vel
            inv_a = np.sum(row * row * im)
            jimp = -coef * sim.dt * vu * psi(coef * inv_a * sim.dt)
            dissipated -= jimp * (vu + 0.5 * inv_a * jimp)
            boundary -= jimp * np.sum((row * vel)[im == 0.0])  # the driver's work
            for dof, g, mi in zip(dofs, row, im, strict=True):
                kick(dof, mi * g * jimp)
    return body_v, point_v, dissipated, boundary


def _momentum(m, body_v, point_v):
    """Linear and angular momentum (a continuum's body row, inverse mass 0, has none)."""
    free = m.body_invm[:, 0] > 0
    mass = np.where(free, 1.0 / np.where(free, m.body_invm[:, 0], 1.0), 0.0)
    inertia = np.where(free, 1.0 / np.where(free, m.body_invm[:, 2], 1.0), 0.0)
    pmass = 1.0 / m.point_invm
    lin = (mass[:, None] * body_v[:, :2]).sum(0) + (pmass[:, None] * point_v).sum(0)
    q, pq = m.body_q, m.point_q
    ang = np.sum(inertia * body_v[:, 2] + mass * (q[:, 0] * body_v[:, 1] - q[:, 1] * body_v[:, 0]))
    ang += np.sum(pmass * (pq[:, 0] * point_v[:, 1] - pq[:, 1] * point_v[:, 0]))
    return lin, ang


def _kinetic(m, body_v, point_v):
    """Kinetic energy of the free degrees of freedom (a continuum's body row has inverse
    mass 0 and no velocity; a held point direction keeps its velocity)."""
    free = m.body_invm > 0
    k = np.sum(body_v[free] ** 2 / m.body_invm[free])
    return 0.5 * (k + np.sum(point_v**2 / m.point_invm[:, None]))


@pytest.mark.parametrize("steps", [1.0, 40.0])  # dt x: c a h from ~1e-3 to beyond 1
def test_the_pass_is_the_probed_reference_conserves_momentum_and_books_its_dissipation(steps):
    model, sim = _assembly()
    sim.dt = steps * 1e-9
    c = sim.contacts
    damped = sim._c_damp[: c.n, 0] > 0
    assert damped.sum() > 500 and (~damped).any()  # live and lost (undamped) contacts
    body_v, point_v = model.body_v.copy(), model.point_v.copy()
    work = np.zeros_like(sim.work)
    damp_contacts(*_args(sim, body_v, point_v, work))
    # the velocity-free factors prepared in ranges (as on threads): the same bits
    for jobs in (2, 3):
        b2, p2, w2 = model.body_v.copy(), model.point_v.copy(), np.zeros_like(sim.work)
        damp_contacts(*_args(sim, b2, p2, w2, n_jobs=jobs))
        np.testing.assert_array_equal(b2, body_v)
        np.testing.assert_array_equal(w2, work)
    ref_b, _, ref_diss, _ = _reference(sim, model.body_v, model.point_v, c.n)
    scale = np.abs(ref_b).max(axis=0)  # (m/s, m/s, rad/s)
    assert scale.min() > 0
    np.testing.assert_allclose(body_v / scale, ref_b / scale, rtol=0, atol=1e-12)
    # every contact damped: the velocities changed by much more than that
    assert np.abs(body_v - model.body_v).max(axis=0) @ (1 / scale) > 1e-3 * steps
    k0 = _kinetic(model, model.body_v, model.point_v)
    k1 = _kinetic(model, body_v, point_v)
    assert work[W_BOUNDARY] == 0.0  # nothing held
    assert work[W_DAMPING] > 0 and math.isclose(work[W_DAMPING], ref_diss, rel_tol=1e-10)
    assert math.isclose(k0 - k1, work[W_DAMPING], rel_tol=1e-9)
    lin0, ang0 = _momentum(model, model.body_v, model.point_v)
    lin1, ang1 = _momentum(model, body_v, point_v)
    p_scale = np.sum(np.abs(model.body_v[:, :2]) / model.body_invm[:, :1])
    np.testing.assert_allclose(lin1, lin0, rtol=0, atol=1e-13 * p_scale)
    l_scale = np.sum(np.abs(model.body_v[:, 2]) / model.body_invm[:, 2])
    l_scale += np.sum(np.abs(model.body_q[:, :2]).max() * p_scale)
    assert abs(ang1 - ang0) < 1e-13 * l_scale


def test_an_isolated_dashpot_decays_exactly_whatever_the_step():
    model, sim = _assembly()
    c = sim.contacts
    i = int(np.flatnonzero(sim._c_damp[: c.n, 0] > 0)[7])
    only = np.zeros_like(sim._c_damp)
    only[i] = sim._c_damp[i]
    only[i, 1] = 0.0  # the normal dashpot alone
    for dt in (1e-12, 1e-9, 1e-7):  # c a h from << 1 to >> 1
        sim.dt = dt
        body_v, point_v = model.body_v.copy(), model.point_v.copy()
        work = np.zeros_like(sim.work)
        damp_contacts(*_args(sim, body_v, point_v, work, c_damp=only))
        # the normal relative velocity before and after, from the reference's probed row
        ref0 = _reference(sim, model.body_v, model.point_v, c.n, c_damp=only)
        np.testing.assert_allclose(body_v, ref0[0], rtol=0, atol=1e-12 * np.abs(body_v).max())
        dv = body_v - model.body_v
        moved = np.flatnonzero(np.abs(dv).sum(axis=1))
        assert moved.size == 2  # the node's body and the segment's
        # the normal relative velocity decays as exp(-c a h), a the pair's inverse
        # effective mass along the normal (rotations included)
        vu0 = _normal_velocity(sim, model, i, model.body_v)
        vu1 = _normal_velocity(sim, model, i, body_v)
        decay = math.exp(-only[i, 0] * _inv_a(sim, model, i) * dt)
        assert math.isclose(vu1 / vu0, decay, rel_tol=1e-9, abs_tol=1e-12)


def _body_row(sim, model, i):
    """The normal dashpot's row over its two bodies (x, y, theta each), for rigid pairs."""
    c = sim.contacts
    node, j = c.node[i], c.seg[i]
    b1 = model.vert_body[sim.node_va[node]]
    b2 = model.vert_body[model.seg_a[j]]
    n = sim._c_damp[i, 2:4]
    p = sim.node_pos[node]
    r1 = p - model.body_q[b1, :2]
    r2 = p + np.array([c.shift[i], 0.0]) - model.body_q[b2, :2]
    g1 = np.array([n[0], n[1], r1[0] * n[1] - r1[1] * n[0]])
    g2 = -np.array([n[0], n[1], r2[0] * n[1] - r2[1] * n[0]])
    return b1, b2, g1, g2


def _normal_velocity(sim, model, i, body_v):
    b1, b2, g1, g2 = _body_row(sim, model, i)
    return g1 @ body_v[b1] + g2 @ body_v[b2]


def _inv_a(sim, model, i):
    b1, b2, g1, g2 = _body_row(sim, model, i)
    return g1**2 @ model.body_invm[b1] + g2**2 @ model.body_invm[b2]


def test_the_pass_on_a_sawcut_with_points_ties_held_plates_and_a_rigid_group():
    run = _small_sawcut()
    sim = run.sim
    m = sim.model
    c = sim.contacts
    # a rigid group of continuum points that grains are tied to: the impulse then moves
    # the whole group, with the group's mass
    seg = c.seg[: c.n][(sim._c_damp[: c.n, 0] > 0) & (m.vert_point[m.seg_a[c.seg[: c.n]]] >= 0)]
    pts = np.unique(m.vert_point[np.concatenate([m.seg_a[seg[:6]], m.seg_b[seg[:6]]])])
    grouped = set(np.concatenate(sim.groups).tolist())
    pts = np.array([p for p in pts if p not in grouped])
    assert pts.size >= 3
    m.point_v[pts] = m.point_v[pts].mean(axis=0)  # (moving as one)
    sim.add_rigid_group(pts)
    # and other such points held in x: the impulses on them are the driver's work
    held_pts = np.unique(m.vert_point[np.concatenate([m.seg_a[seg[20:40]], m.seg_b[seg[20:40]]])])
    held_pts = np.setdiff1d(held_pts, np.concatenate(sim.groups))
    assert held_pts.size >= 3
    sim.hold_points(held_pts, directions=(0,))
    kinds = {"points": 0, "bodies": 0}
    for arr in (m.seg_a[c.seg[: c.n]], sim.node_va[c.node[: c.n]]):
        kinds["points"] += int((m.vert_point[arr] >= 0).sum())
        kinds["bodies"] += int((m.vert_point[arr] < 0).sum())
    assert kinds["points"] > 50 and kinds["bodies"] > 500
    sim.dt = 2e-9
    body_v, point_v = m.body_v.copy(), m.point_v.copy()
    work = np.zeros_like(sim.work)
    damp_contacts(*_args(sim, body_v, point_v, work))
    ref_b, ref_p, ref_diss, ref_bnd = _reference(sim, m.body_v, m.point_v, c.n)
    scale = np.abs(ref_b).max(axis=0)  # (m/s, m/s, rad/s)
    assert scale.min() > 0
    np.testing.assert_allclose(body_v / scale, ref_b / scale, rtol=0, atol=1e-12)
    np.testing.assert_allclose(point_v, ref_p, rtol=0, atol=1e-12 * np.abs(m.point_v).max())
    assert np.ptp(point_v[pts], axis=0).max() < 1e-12  # the group still moves as one
    assert np.abs(point_v[pts] - m.point_v[pts]).max() > 0  # and was moved
    assert math.isclose(work[W_DAMPING], ref_diss, rel_tol=1e-9)
    # held directions keep their velocity; the work on them is the driver's, and the
    # kinetic energy changes by what the driver did less what the dashpots dissipated
    held = sim.point_hold
    np.testing.assert_array_equal(point_v[held], m.point_v[held])
    assert abs(work[W_BOUNDARY]) > 1e-3 * work[W_DAMPING]
    assert math.isclose(work[W_BOUNDARY], ref_bnd, rel_tol=1e-9)
    k0, k1 = _kinetic(m, m.body_v, m.point_v), _kinetic(m, body_v, point_v)
    assert math.isclose(k1 - k0, work[W_BOUNDARY] - work[W_DAMPING], rel_tol=1e-9,
                        abs_tol=1e-12 * k0)  # fmt: skip
    lin0, _ = _momentum(m, m.body_v, m.point_v)
    lin1, _ = _momentum(m, body_v, point_v)
    # momentum: conserved but for the impulses on held x directions
    free = m.body_invm[:, 0] > 0
    p_scale = np.sum(np.abs(m.body_v[free, 1]) / m.body_invm[free, 0])
    p_scale += np.sum(np.abs(m.point_v[:, 1]) / m.point_invm)
    assert abs(lin1[1] - lin0[1]) < 1e-12 * p_scale
    assert abs(lin1[0] - lin0[0]) > 1e-9 * p_scale  # (x: the held points took impulses)


def test_split_damping_steps_stably_beyond_the_explicit_bound():
    scene = load_scene("demo", grain_size=100e-6, fault_surface="flat")
    run = SawcutRun(scene.spec(), time_step=None)
    sim = run.sim
    explicit = run.step_bound  # the eigenvalue bound with the dashpots in it
    run.advance(100)
    sim.damping = "split"
    split = sim.use_eigen_step_bound()
    assert split > 1.5 * explicit  # on this sample the dashpots halve the explicit step
    sim.dt = 0.8 * split
    assert sim.dt > 1.2 * explicit
    e0 = sim.energies()
    run.advance(1500)
    e = sim.energies()
    assert np.isfinite(e["kinetic_energy"]) and e["kinetic_energy"] < 10 * max(
        e0["kinetic_energy"], 1e-3 * e["external_work"]
    )
    # the energy balance closes as well as the explicit scheme's does (about 2e-3 of the
    # external work on the demo, docs/time_step.md)
    assert abs(e["residual"]) < 5e-3 * abs(e["external_work"])
    assert e["damping_work"] > e0["damping_work"] > 0
    # the explicit scheme refuses that step on the same contacts, on its eigenvalue bound
    sim.damping = "explicit"
    assert sim.use_eigen_step_bound() < sim.dt
    with pytest.raises(TimeStepError, match="exceeds the critical step"):
        sim.check_time_step(sim.dt)


def test_the_damping_scheme_is_checked():
    _, sim = _assembly()
    with pytest.raises(ValueError, match=r"damping is 'implicit'; expected one of 'explicit'"):
        sim.damping = "implicit"
    assert sim.damping == "split"


def test_psi_is_expm1_s_to_round_off():
    xs = np.concatenate([np.logspace(-14, 3, 3000), np.linspace(0.24, 0.26, 41),
                         np.linspace(35.9, 36.1, 41)])  # fmt: skip
    exact = -np.expm1(-xs) / xs
    got = np.array([psi(x) for x in xs])
    assert np.max(np.abs(got - exact) / exact) < 2e-15
    assert psi(0.0) == 1.0


@pytest.mark.slow
def test_a_split_damping_fault_run_resumes_to_the_same_bits(tmp_path, same_run_files):
    opts = dict(grain_size=100e-6, t_end=8e-6, isotropic_duration=5e-6, snapshot_interval=1e-6,
                fault_surface="flat", damping="split", time_step=1.0)  # fmt: skip
    # (a time step above the bound: the run takes 0.8 x the bound, the split scheme's)
    scene = load_scene("demo", **opts)
    whole = simulate(scene, tmp_path / "whole.nc", progress=False)
    explicit = load_scene("demo", **(opts | {"damping": "explicit"}))
    with xr.open_dataset(whole, engine="h5netcdf") as ds:
        assert ds.attrs["damping"] == "split"
        dt = ds.attrs["time_step"]
    stopped = simulate(scene, tmp_path / "stopped.nc", progress=False, stop_at=6.1e-6)
    resume(stopped, progress=False)
    same_run_files(whole, stopped)
    # the step is the split bound's, above what the explicit scheme allows on this sample
    run = SawcutRun(explicit.spec(), time_step=None)
    assert dt > 1.15 * run.step_bound


def test_at_a_tiny_step_the_impulses_are_the_explicit_dashpot_forces():
    """c a h << 1: J = -c h v_u (1 + O(c a h)), so the pass's velocity change over h is the
    explicit kernel's damping force through M^-1: the split kernel's coefficients and
    normals are the explicit scheme's dashpots."""
    from labquake.solver.integration._dynamics_kernels import CAT_DAMPING

    model, sim = _assembly()
    sim.damping = "explicit"  # (recomputes the forces: the explicit dashpots at this state)
    force = sim.body_fcat[:, CAT_DAMPING, :].copy()
    assert np.abs(force).max() > 0
    sim.damping = "split"  # (the kernel writes the dashpots at the same state)
    sim.dt = 1e-16
    body_v, point_v = model.body_v.copy(), model.point_v.copy()
    damp_contacts(*_args(sim, body_v, point_v, np.zeros_like(sim.work)))
    rate = (body_v - model.body_v) / sim.dt
    expected = force * model.body_invm
    scale = np.abs(expected).max(axis=0)
    np.testing.assert_allclose(rate / scale, expected / scale, rtol=0, atol=1e-6)


def test_a_point_in_two_rigid_groups_is_refused():
    """A point moves with one rigid group: a group sharing points with another is refused
    naming the group, and the groups stay as they were."""
    sim = _small_sawcut().sim
    assert sim.groups
    before = [g.copy() for g in sim.groups]
    with pytest.raises(ValueError, match=r"in rigid group 0 already; expected disjoint"):
        sim.add_rigid_group(sim.groups[0][:1])
    assert len(sim.groups) == len(before)
    assert all(np.array_equal(a, b) for a, b in zip(sim.groups, before, strict=True))
