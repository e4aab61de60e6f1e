"""Contacts and rigid-body dynamics: kernels vs reference, energy, stability, hard cases."""

import numpy as np
import pytest

from labquake.solver import CZMParams
from labquake.solver.contact.history import rebuild_contacts
from labquake.solver.contact.reference import contact_forces_reference
from labquake.solver.grains.tessellation import generate_tessellation
from labquake.solver.integration.dynamics import Simulation, TimeStepError
from labquake.solver.model import build_model

D = 180e-6
CZM = CZMParams(k=2.2e14, p_lim=50e6, p_res=10e6, delta_res=4e-6, delta_loss=8e-6)
ELASTIC = CZMParams(k=2.2e14, p_lim=50e6, p_res=10e6, delta_res=4e-6, delta_loss=8e-6, gamma=0.0)


def assembly(nx=5, ny=5, seed=1, plates=False):
    t = generate_tessellation(nx * D, ny * D, D, seed=seed)
    return build_model(t, 2700.0, plates=plates)


def perturb(model, speed, seed=0):
    rng = np.random.default_rng(seed)
    g = model.n_grains
    model.body_v[:g, :2] = rng.normal(0, speed, (g, 2))
    model.body_v[:g, 2] = rng.normal(0, speed / D, g)


def test_conformal_assembly_starts_bonded_and_force_free():
    m = assembly(6, 6)
    sim = Simulation(m, CZM, dt=1e-10)
    c = sim.contacts
    bonded = c.bonded[: c.n] == 1
    # every node on an inner edge faces exactly one segment of one neighbour
    inner_nodes = np.unique(c.node[: c.n][bonded])
    assert inner_nodes.size == bonded.sum()
    x = m.node_positions()
    on_boundary = (
        (np.abs(x[:, 0]) < 1e-12)
        | (np.abs(x[:, 0] - 6 * D) < 1e-12)
        | (np.abs(x[:, 1]) < 1e-12)
        | (np.abs(x[:, 1] - 6 * D) < 1e-12)
    )
    assert inner_nodes.size == (~on_boundary).sum()
    assert np.max(np.abs(sim.body_fcat)) < 1e-9 * CZM.p_lim * D
    # per side (the default) each side's contacts carry their node's whole tributary
    # length (the interface twice over); shared, half of it (the interface once)
    assert c.w[: c.n][bonded].sum() == pytest.approx(m.node_weight[~on_boundary].sum())
    shared = Simulation(assembly(6, 6), CZM, dt=1e-10, czm_weighting="shared").contacts
    w = shared.w[: shared.n][shared.bonded[: shared.n] == 1].sum()
    assert w == pytest.approx(0.5 * m.node_weight[~on_boundary].sum())
    with pytest.raises(ValueError, match="czm_weighting is 'half'"):
        Simulation(assembly(2, 2), CZM, dt=1e-10, czm_weighting="half")


def _reference_and_kernel(sim):
    """The body forces of the slow reference on the contacts' state as it is, then the
    kernel's (contact and plate categories), which update the state."""
    from types import SimpleNamespace

    m, c = sim.model, sim.contacts
    snapshot = {
        f: getattr(c, f)[: c.n].copy() for f in ("dt", "t", "damage", "dmax", "slip", "lost")
    }
    hist = SimpleNamespace(n=c.n, node=c.node, seg=c.seg, w=c.w, law=c.law, **snapshot)
    expected, _ = contact_forces_reference(m, hist, CZM, sim.law[1, 0], sim.law[1, 1])
    sim._forces()
    return expected, sim.body_fcat[:, 0] + sim.body_fcat[:, 1]


def test_force_kernel_matches_the_reference():
    m = assembly(5, 5, plates=True)
    sim = Simulation(m, CZM, dt=1e-10)
    rng = np.random.default_rng(3)
    g = m.n_grains
    # a state with compression, tension, damage and sliding on the plates
    m.body_q[:g, :2] += rng.normal(0, 0.3e-6, (g, 2))
    m.body_q[:g, 2] += rng.normal(0, 0.3e-6 / D, g)
    m.body_q[g + 1, 1] -= 0.5e-6
    m.body_v[:g] = rng.normal(0, 0.05, (g, 3)) * [1, 1, 1 / D]
    c = sim.contacts
    c.dt[: c.n] += rng.normal(0, 0.5e-6, c.n)
    expected, got = _reference_and_kernel(sim)
    scale = np.abs(expected).max()
    assert scale > 1e3  # the state carries real forces
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * scale)
    assert (c.damage[: c.n][c.bonded[: c.n] == 1] > 0).any()


def test_force_kernel_matches_the_reference_at_rupture_retouch_and_zero_gap():
    """The states the perturbed comparison above never reaches, where the dashpot's
    stiffness is not the last step's: a bond that breaks in this step, a lost contact
    that touches again (elastic in shear from its new slip), and the conformal start's
    gaps of exactly zero (no stress, but the stiffness of an intact bond).  The reference
    took the stiffness from the slip before the update and gave no dashpot where the
    stress was zero: 790 N against the kernel's damped 1010 N on a breaking bond."""
    m = assembly(5, 5, plates=True)
    sim = Simulation(m, CZM, dt=1e-10)
    rng = np.random.default_rng(4)
    g = m.n_grains
    m.body_v[:g] = rng.normal(0, 0.05, (g, 3)) * [1, 1, 1 / D]  # gaps of zero: dashpots
    c = sim.contacts
    cohesive = np.flatnonzero((c.law[: c.n] == 0) & (c.bonded[: c.n] == 1))
    breaking, retouching = cohesive[0::3], cohesive[1::3]
    # beyond delta_res in shear at this step, from a damage of 0.9: broken now, capped
    c.dt[breaking] = rng.choice([-1.0, 1.0], breaking.size) * 1.3 * CZM.delta_res
    c.damage[breaking] = 0.9
    c.dmax[breaking] = 0.9 * CZM.delta_res + 0.1 * CZM.delta_lim
    c.lost[retouching] = True
    c.damage[retouching] = 1.0
    c.slip[retouching] = rng.normal(0, 2e-6, retouching.size)  # (reset at the touch)
    c.dt[retouching] += rng.normal(0, 1e-6, retouching.size)
    expected, got = _reference_and_kernel(sim)
    scale = np.abs(expected).max()
    assert scale > 1e3
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12 * scale)
    # the states were reached: broken now, touching again (those whose conformal gap
    # rounded to <= 0; the others stay lost), and the rest at zero stress
    assert (c.damage[breaking] == 1.0).all()
    touched = retouching[c.lost[retouching] == 0]
    assert touched.size > 10 and np.array_equal(c.slip[touched], c.dt[touched])
    undamped = Simulation(assembly(5, 5, plates=True), ELASTIC, dt=1e-10)
    undamped.model.body_v[:] = m.body_v
    undamped._forces()
    assert np.abs(undamped.body_fcat[:g, 0]).max() < 1e-9 * scale  # the zero gaps: no stress
    assert np.abs(sim.body_fcat[:g, 0] - undamped.body_fcat[:g, 0]).max() > 1e-3 * scale


def test_momentum_is_conserved_by_the_contact_forces():
    m = assembly(5, 5)
    sim = Simulation(m, CZM, dt=1e-9)
    perturb(m, 0.5)
    inv = m.body_invm[:, 0]
    p0 = (m.body_v[:, :2] / inv[:, None]).sum(axis=0)
    sim.run(2000)
    p1 = (m.body_v[:, :2] / inv[:, None]).sum(axis=0)
    mass = (1 / inv).sum()
    np.testing.assert_allclose(p1, p0, atol=1e-12 * 0.5 * mass)


def _energy_run(dt_fraction, n_steps, speed=2e-3, record=True):
    m = assembly(4, 4, seed=2)
    sim = Simulation(m, ELASTIC, dt=1e-12)
    perturb(m, speed, seed=5)
    sim.dt = dt_fraction * sim.critical_time_step()
    sim.initial_energy = sim.kinetic_energy()
    e = sim.run(n_steps, record_energy=record)
    return sim, e.sum(axis=1)


@pytest.mark.slow
def test_undamped_intact_assembly_has_no_secular_energy_drift():
    sim, total = _energy_run(0.5, 100_000)
    c = sim.contacts
    assert (c.damage[: c.n][c.bonded[: c.n] == 1] == 0).all()  # stayed intact
    first, last = total[:10_000].mean(), total[-10_000:].mean()
    assert abs(last - first) / first < 1e-5
    assert sim.dropped_live == 0 and sim.stuck_walks == 0


def test_energy_fluctuation_shrinks_at_second_order():
    # same physical duration, dt halved twice: fluctuation / 4 each time
    stds = []
    for frac, n in ((0.4, 4000), (0.2, 8000), (0.1, 16000)):
        _, total = _energy_run(frac, n)
        stds.append(total.std() / total.mean())
    ratios = np.array(stds[:-1]) / np.array(stds[1:])
    assert np.all((ratios > 3.3) & (ratios < 4.7)), (stds, ratios)


def test_step_above_the_critical_step_is_refused_with_the_limit():
    m = assembly(4, 4)
    sim = Simulation(m, ELASTIC, dt=1e-12)
    limit = sim.critical_time_step()
    with pytest.raises(TimeStepError, match=f"{limit:.6g}"):
        Simulation(assembly(4, 4), ELASTIC, dt=1.01 * limit)
    # at the limit the (conservative) bound is stable: energy stays bounded
    perturb(m, 2e-3)
    sim.dt = limit
    sim.initial_energy = sim.kinetic_energy()
    total = sim.run(20_000, record_energy=True).sum(axis=1)
    assert np.isfinite(total).all()
    assert total.max() < 1.5 * sim.initial_energy


def test_overflowing_capacity_is_reallocated_not_dropped():
    m = assembly(5, 5)
    sim = Simulation(m, CZM, dt=1e-10)
    small, report = rebuild_contacts(
        sim.contacts.__class__.empty(4), m, sim.node_pos, sim.vert_pos, sim.margin,
        CZM.delta_lim, initial=True, candidate_capacity=8, drop_gap=sim._drop_gap,
        convex=sim._convex,
    )  # fmt: skip
    assert report.reallocations >= 1 and report.dropped_lost > 0
    assert small.n == sim.contacts.n
    np.testing.assert_array_equal(small.node[: small.n], sim.contacts.node[: sim.contacts.n])
    np.testing.assert_array_equal(small.seg[: small.n], sim.contacts.seg[: sim.contacts.n])
    np.testing.assert_array_equal(small.bonded[: small.n], sim.contacts.bonded[: sim.contacts.n])


def _slider(n_segments=30):
    """A square grain on a kinematic floor whose top is cut into many short segments."""
    from labquake.solver.model import Model, _polygon_bodies

    h = D / 3
    top = np.stack([np.linspace(n_segments * h, 0, n_segments + 1), np.zeros(n_segments + 1)], 1)
    floor = np.vstack([[[0.0, -D], [n_segments * h, -D]], top])
    square = np.array([[0, 0], [D, 0], [D, D], [0, D]], float) + np.array([h, 0.0])
    polys = [square - square.mean(0), floor - floor.mean(0)]
    body, local, a, b, nxt, prv = _polygon_bodies(polys)
    seg_grain = np.flatnonzero(body == 0)
    la = local[a[seg_grain]]
    lb = local[b[seg_grain]]
    from labquake.solver.model import GAUSS

    q = np.array([[*square.mean(0), 0.0], [*floor.mean(0), 0.0]])
    return Model(
        body_q=q,
        body_v=np.zeros((2, 3)),
        body_invm=np.zeros((2, 3)),  # both kinematic: the test prescribes the motion
        body_mass=np.array([np.inf, np.inf]),
        body_radius=np.hypot(*local.T).max() * np.ones(2),
        n_grains=1,
        vert_body=body,
        vert_local=local,
        seg_a=a,
        seg_b=b,
        seg_body=body.copy(),
        seg_next=nxt,
        seg_prev=prv,
        node_body=np.zeros(2 * seg_grain.size, np.int64),
        node_xi=np.repeat(GAUSS, seg_grain.size),
        node_weight=np.tile(0.5 * np.hypot(*(lb - la).T), 2),
        node_seg=np.tile(seg_grain, 2),
        grain_size=D,
    ), h


def test_node_sliding_across_many_segments_keeps_its_contact_and_gap():
    m, h = _slider()
    sim = Simulation(m, CZM, dt=1e-9)
    c = sim.contacts
    bottom = np.flatnonzero(np.abs(m.node_positions()[:, 1]) < 1e-15)
    assert bottom.size == 2
    keys0 = set(zip(c.node[: c.n].tolist(), c.body[: c.n].tolist(), strict=True))
    seg0 = {int(c.node[i]): int(c.seg[i]) for i in range(c.n) if c.body[i] == 1}
    m.body_v[0, 0] = 10.0  # m/s along the floor
    sim.run(round(20 * h / (10.0 * 1e-9)))  # slide 20 segments
    c = sim.contacts
    keys1 = set(zip(c.node[: c.n].tolist(), c.body[: c.n].tolist(), strict=True))
    assert sim.rebuilds > 2 and sim.dropped_live == 0 and sim.stuck_walks == 0
    for node in bottom:
        i = np.flatnonzero((c.node[: c.n] == node) & (c.body[: c.n] == 1))
        assert i.size == 1  # the same contact survived every rebuild and handover
        i = i[0]
        # the floor's top runs from x = L to 0: moving +x is -tangent, 20 segments
        assert c.dt[i] == pytest.approx(-20 * h, rel=1e-9)
        assert c.seg[i] == seg0[node] - 20  # handed over 20 times, one segment each
        assert c.dn[i] == pytest.approx(0.0, abs=1e-15)
    assert {(n, 1) for n in bottom} <= keys0 & keys1


def test_corner_bounds_of_a_square_and_a_membrane_end():
    from labquake.solver.model import Model, _polygon_bodies

    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) * 0.5 * D
    body, local, seg_a, seg_b, seg_next, seg_prev = _polygon_bodies([square, square + 2 * D])
    m = Model(
        body_q=np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]), body_v=np.zeros((2, 3)),
        body_invm=np.ones((2, 3)), body_mass=np.ones(2), body_radius=np.ones(2), n_grains=2,
        vert_body=body, vert_local=local, seg_a=seg_a, seg_b=seg_b, seg_body=body,
        seg_next=seg_next, seg_prev=seg_prev, node_body=np.zeros(0, np.int64),
        node_xi=np.zeros(0), node_weight=np.zeros(0), node_seg=np.zeros(0, np.int64),
        grain_size=D,
    )  # fmt: skip
    sim = Simulation(m, CZM, dt=1e-12, bond=False)
    # a right angle: tan(45 deg) = 1, within round-off, at both ends of every segment
    np.testing.assert_allclose(sim.seg_corner, 1.0, rtol=1e-8)
    assert np.all(sim.seg_corner >= 1.0)


def test_narrow_phase_guard_changes_no_bit(monkeypatch):
    """The guard that skips the neighbour faces' gaps of a node far from its segment's
    corners: a compressed, damaging assembly gives the same bits with it and without it."""

    def run(guard):
        m = assembly(8, 8, seed=3, plates=True)
        sim = Simulation(m, CZM, dt=1e-9, global_damping=0.0)
        if not guard:
            no_bounds = lambda self: np.full((self.model.seg_a.size, 2), np.inf)  # noqa: E731
            monkeypatch.setattr(Simulation, "_corner_bounds", no_bounds)
            sim.seg_corner = sim._corner_bounds()
        g = m.n_grains
        m.body_v[g + 1, 1] = -2.0  # the top plate crushes the assembly
        perturb(m, 0.05, seed=4)
        sim.run(3000)
        monkeypatch.undo()
        c = sim.contacts
        if guard:
            # most compressed contacts are far from their segment's corners: the guard acts
            v = sim.vert_pos
            seg = c.seg[: c.n]
            length = np.linalg.norm(v[m.seg_b[seg]] - v[m.seg_a[seg]], axis=1)
            t, depth = c.t[: c.n], -c.dn[: c.n]
            far = (
                (depth > 0)
                & ((1 - t) * length > depth * sim.seg_corner[seg, 1])
                & (t * length > depth * sim.seg_corner[seg, 0])
            )
            assert far.sum() > 0.5 * (depth > 0).sum() > 100
        return m.body_q.copy(), m.body_v.copy(), c.dt[: c.n].copy(), c.damage[: c.n].copy()

    with_guard, without = run(True), run(False)
    for a, b in zip(with_guard, without, strict=True):
        np.testing.assert_array_equal(a, b)
    assert with_guard[3].max() > 0  # bonds damaged: the hard part of the law was exercised


def test_eigenvalue_step_bound_is_the_sharp_limit_of_a_bonded_assembly():
    """The Lanczos bound on the contact springs (undamped): above the Gershgorin bound,
    and sharp: 3 % below it a perturbation stays bounded, 10 % above it grows."""
    m = assembly(4, 4)
    sim = Simulation(m, ELASTIC, dt=1e-12)
    gershgorin = sim.critical_time_step()
    limit = sim.stable_time_step()
    assert gershgorin <= limit < 3.0 * gershgorin
    for fraction, grows in ((0.97, False), (1.10, True)):
        m = assembly(4, 4)
        sim = Simulation(m, ELASTIC, dt=1e-12)
        perturb(m, 1e-4, seed=2)
        sim.dt = fraction * limit  # past the constructor's (Gershgorin) check on purpose
        e0 = sim.kinetic_energy()
        with np.errstate(all="ignore"):
            total = sim.run(3000, record_energy=True)[:, :2].sum(axis=1)
        bounded = bool(np.all(np.isfinite(total)) and total.max() < 2.0 * e0)
        assert bounded != grows, (fraction, total.max() / e0)


def test_eigen_step_check_remeasures_before_refusing():
    m = assembly(4, 4)
    sim = Simulation(m, ELASTIC, dt=1e-12)
    limit = sim.use_eigen_step_bound()
    assert sim.step_ratio == pytest.approx(limit / sim.critical_time_step(), rel=1e-12)
    sim.check_time_step(0.99 * limit)  # above Gershgorin, below the eigenvalue bound
    with pytest.raises(TimeStepError, match="exceeds the critical step"):
        sim.check_time_step(1.01 * limit)


def test_count_missing_agrees_with_isin():
    """The live-contact invariant's count: keys not in a sorted key list."""
    from labquake.solver.contact.history import count_missing

    rng = np.random.default_rng(4)
    sorted_keys = np.unique(rng.integers(0, 1000, 300))
    keys = rng.integers(-5, 1010, 500)
    assert count_missing(keys, sorted_keys) == int((~np.isin(keys, sorted_keys)).sum()) > 0
    assert count_missing(keys, sorted_keys[:0]) == keys.size
    assert count_missing(keys[:0], sorted_keys) == 0


def test_match_sorted_agrees_with_searchsorted():
    """The rebuild's walk along the new and old key lists finds what a binary search does,
    and moves exactly the matched contacts' state."""
    from labquake.solver.contact._kernels import match_sorted, take_matched

    rng = np.random.default_rng(5)
    old = np.unique(rng.integers(0, 3000, 900))
    new = np.unique(rng.integers(-10, 3100, 1000))
    match = match_sorted(new, old)
    pos = np.minimum(np.searchsorted(old, new), old.size - 1)
    expected = np.where(old[pos] == new, pos, -1)
    np.testing.assert_array_equal(match, expected)
    assert 0 < (match >= 0).sum() < new.size
    assert (match_sorted(new, old[:0]) == -1).all() and match_sorted(new[:0], old).size == 0
    state = rng.normal(size=old.size)
    dst = np.full(new.size, np.nan)
    take_matched(dst, state, match)
    np.testing.assert_array_equal(dst[match >= 0], state[match[match >= 0]])
    assert np.isnan(dst[match < 0]).all()


def test_a_rebuild_into_the_spare_history_gives_the_same_list():
    """rebuild_contacts(spare=...) refills the spare's arrays (stale entries from another
    list in them) and returns what a rebuild into fresh arrays returns."""
    from dataclasses import fields

    from labquake.solver.contact.history import ContactHistory

    m = assembly(5, 5)
    sim = Simulation(m, CZM, dt=1e-10)
    m.body_q[:, :2] += np.random.default_rng(2).normal(scale=0.02 * D, size=(m.n_bodies, 2))
    sim._update_points()
    args = (sim.contacts, m, sim.node_pos, sim.vert_pos, sim.margin, CZM.delta_lim)
    fresh, _ = rebuild_contacts(*args)
    spare = ContactHistory.empty(2 * sim.contacts.capacity)
    for f in fields(ContactHistory):
        if f.name != "n":
            getattr(spare, f.name)[:] = 7  # stale
    reused, _ = rebuild_contacts(*args, spare=spare)
    assert reused is spare and reused.n == fresh.n > 0
    for f in fields(ContactHistory):
        if f.name != "n":
            a, b = getattr(reused, f.name), getattr(fresh, f.name)
            np.testing.assert_array_equal(a[: fresh.n], b[: fresh.n], err_msg=f.name)
    # a spare too small, or the history itself, is not reused
    assert rebuild_contacts(*args, spare=ContactHistory.empty(1))[0] is not spare
    assert rebuild_contacts(*args, spare=sim.contacts)[0] is not sim.contacts


def _broad_phase_brute_force(model, node_pos, vert_pos, margin, period=0.0):
    """Every (node, foreign body) pair closer than ``margin``: all segments tried, the
    nearest kept (ties to the lower segment id), the periodic image as the kernel picks it
    (the nearest to each segment's midpoint)."""
    from labquake.solver.contact._kernels import segment_distance

    found = {}
    for n in range(node_pos.shape[0]):
        px, py = node_pos[n]
        for s in range(model.seg_a.size):
            body = int(model.seg_body[s])
            if body == model.node_body[n]:
                continue
            a, b = model.seg_a[s], model.seg_b[s]
            shift = 0.0
            if period > 0:
                mid = 0.5 * (vert_pos[a, 0] + vert_pos[b, 0])
                shift = period * np.floor((mid - px) / period + 0.5)
            dist, t = segment_distance(px + shift, py, *vert_pos[a], *vert_pos[b])
            if dist < margin and ((n, body) not in found or dist < found[n, body][0]):
                found[n, body] = (dist, s, t, shift)
    return found


@pytest.mark.parametrize("periodic", [False, True])
def test_broad_phase_finds_the_brute_force_pairs(periodic):
    """The cell lists drop no pair and keep the nearest segment: the same pairs, segments,
    parameters and images as trying every segment, on a perturbed assembly with a margin
    of a tenth of a grain."""
    from labquake.solver.contact._kernels import broad_phase

    m = assembly(4, 4, seed=3)
    sim = Simulation(m, CZM, dt=1e-10)
    rng = np.random.default_rng(8)
    m.body_q[:, :2] += rng.normal(scale=0.03 * D, size=(m.n_bodies, 2))
    m.body_q[:, 2] += rng.normal(scale=0.02, size=m.n_bodies)
    sim._update_points()
    margin = 0.1 * D
    period = 4 * D if periodic else 0.0
    cap = 20 * sim.node_pos.shape[0]
    out = [np.empty(cap, np.int64) for _ in range(3)] + [np.empty(cap), np.zeros(cap)]
    n = broad_phase(sim.node_pos, m.node_body, sim.vert_pos, m.seg_a, m.seg_b, m.seg_body,
                    margin, 0.8 * D, *out, period)  # fmt: skip
    expected = _broad_phase_brute_force(m, sim.node_pos, sim.vert_pos, margin, period)
    got = {(int(out[0][i]), int(out[1][i])): (int(out[2][i]), out[3][i], out[4][i])
           for i in range(n)}  # fmt: skip
    assert n == len(got) == len(expected) > 2 * m.n_bodies
    for key, (_, s, t, shift) in expected.items():
        assert got[key] == (s, t, shift), key


@pytest.mark.parametrize("periodic", [False, True])
def test_threaded_broad_phase_gives_the_serial_list(periodic):
    """Nodes scanned in ranges on the threads: the serial list, pair for pair and in order,
    for any number of ranges; a share of the capacity too small is an overflow reported
    above the capacity (the caller reallocates), never a dropped pair."""
    from labquake.solver.contact._kernels import broad_phase, broad_phase_parallel

    m = assembly(4, 4, seed=3)
    sim = Simulation(m, CZM, dt=1e-10)
    m.body_q[:, :2] += np.random.default_rng(8).normal(scale=0.03 * D, size=(m.n_bodies, 2))
    sim._update_points()
    period = 4 * D if periodic else 0.0

    def run(kernel, cap, *extra):
        out = [np.zeros(cap, np.int64) for _ in range(3)] + [np.zeros(cap), np.zeros(cap)]
        n = kernel(sim.node_pos, m.node_body, sim.vert_pos, m.seg_a, m.seg_b, m.seg_body,
                   0.1 * D, 0.8 * D, *out, period, *extra)  # fmt: skip
        return n, [a[: min(n, cap)] for a in out]

    cap = 20 * sim.node_pos.shape[0]
    n, serial = run(broad_phase, cap)
    assert n > 2 * m.n_bodies
    for n_jobs in (1, 2, 3, 7):
        n_par, par = run(broad_phase_parallel, cap, n_jobs)
        assert n_par == n
        for a, b in zip(serial, par, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"{n_jobs} ranges")
        # room for all pairs in total but not in every range's share
        tight = n + 1
        n_tight, got = run(broad_phase_parallel, tight, n_jobs)
        if n_jobs > 1:
            assert n_tight > tight
        # what the caller does then: grow and retry until it fits, with the same result
        while n_tight > tight:
            tight = int(1.5 * n_tight) + 16
            n_tight, got = run(broad_phase_parallel, tight, n_jobs)
        assert n_tight == n
        for a, b in zip(serial, got, strict=True):
            np.testing.assert_array_equal(a, b)


def _corner_bounds_numpy(vert_pos, vert_point, seg_a, seg_b, seg_next, seg_prev):
    """The numpy version that ``corner_bounds`` replaced (stop 17), as the reference."""
    e = vert_pos[seg_b] - vert_pos[seg_a]
    with np.errstate(invalid="ignore", divide="ignore"):
        t = e / np.linalg.norm(e, axis=1)[:, None]
    deformable = (vert_point[seg_a] >= 0) | (vert_point[seg_b] >= 0)
    out = np.zeros((seg_a.size, 2))
    for col, nb in ((1, seg_next), (0, seg_prev)):
        has = nb >= 0
        mine, other = t[has], t[nb[has]]
        first, second = (mine, other) if col == 1 else (other, mine)
        phi = np.arctan2(first[:, 0] * second[:, 1] - first[:, 1] * second[:, 0],
                         np.einsum("ij,ij->i", first, second))  # fmt: skip
        soft = deformable[has] | deformable[nb[has]]
        phi_eff = np.where(soft, phi + 0.05, phi * (1 + 1e-9) + 1e-12)
        with np.errstate(invalid="ignore"):
            bound = np.where((phi > 0) & (phi_eff < np.pi - 1e-6), np.tan(0.5 * phi_eff), np.inf)
        out[has, col] = bound
    return out


def test_corner_bounds_match_the_numpy_version_on_any_contour():
    """Closed and open contours, convex and reflex corners, deformable vertices and a
    segment of zero length: the numba pass puts 0 (open ends) and inf (reflex, reversed,
    degenerate) where the numpy version did, and the finite bounds agree to round-off
    (their arctan2 and tan differ in the last bits)."""
    from labquake.solver.integration._dynamics_kernels import corner_bounds

    rng = np.random.default_rng(12)
    pos, point, seg_a, seg_b, nxt, prv = [], [], [], [], [], []
    for k in range(60):
        n = int(rng.integers(3, 9))
        closed = k % 3 != 0
        ang = np.sort(rng.uniform(0, 2 * np.pi, n))
        r = rng.uniform(0.5, 1.5, n) * D
        v0 = len(pos)
        pos += list(np.c_[r * np.cos(ang), r * np.sin(ang)] + rng.normal(size=2) * D)
        if k == 5:
            pos[v0 + 1] = pos[v0].copy()  # a collapsed edge
        point += list(np.where(rng.random(n) < 0.2, 1, -1))
        m = n if closed else n - 1
        s0 = len(seg_a)
        for i in range(m):
            seg_a.append(v0 + i)
            seg_b.append(v0 + (i + 1) % n)
            nxt.append(s0 + (i + 1) % m if closed or i < m - 1 else -1)
            prv.append(s0 + (i - 1) % m if closed or i > 0 else -1)
    args = [np.array(pos, float), np.array(point, np.int64)] + [
        np.array(a, np.int64) for a in (seg_a, seg_b, nxt, prv)
    ]
    got = corner_bounds(*args)
    ref = _corner_bounds_numpy(*args)
    assert np.array_equal(got == 0, ref == 0) and np.array_equal(np.isinf(got), np.isinf(ref))
    finite = np.isfinite(ref) & (ref > 0)
    assert finite.sum() > 100 and np.isinf(got).sum() > 10 and (got == 0).sum() > 10
    np.testing.assert_allclose(got[finite], ref[finite], rtol=1e-13)


def test_threaded_rebuild_with_kept_arrays_gives_the_serial_list():
    """rebuild_contacts on the threads, reusing the broad phase's kept output arrays (and
    overflowing them), returns the serial rebuild's list field for field, and nothing it
    returns shares memory with the kept arrays (the next rebuild overwrites them)."""
    from dataclasses import fields

    m = assembly(6, 6, seed=4)
    sim = Simulation(m, CZM, dt=1e-10)
    m.body_q[:, :2] += np.random.default_rng(6).normal(scale=0.02 * D, size=(m.n_bodies, 2))
    sim._update_points()
    args = (sim.contacts, m, sim.node_pos, sim.vert_pos, sim.margin, CZM.delta_lim)
    serial, _ = rebuild_contacts(*args)
    for n_jobs in (2, 3, 7):
        scratch = []
        for size in (None, 8):  # first a fresh list, then kept arrays far too small
            if size:
                scratch[:] = [np.empty(size, a.dtype) for a in scratch]
            got, _ = rebuild_contacts(*args, n_jobs=n_jobs, scratch=scratch)
            assert got.n == serial.n and len(scratch) == 5
            for f in fields(type(serial)):
                if f.name == "n":
                    continue
                a, b = getattr(serial, f.name)[: serial.n], getattr(got, f.name)[: got.n]
                np.testing.assert_array_equal(a, b, err_msg=f"{f.name}, {n_jobs} ranges")
                assert not any(np.shares_memory(getattr(got, f.name), k) for k in scratch)


def test_a_run_cut_into_single_steps_has_the_bits_of_one_call():
    """The step keeps the total force of each direction for the next first kick; a run of
    N steps in one call and in N calls of one step (each starting from the force arrays)
    must agree bit for bit, through rebuilds."""
    states = []
    for calls in (1, 400):
        m = assembly(5, 5, seed=2)
        perturb(m, 40.0, seed=3)  # fast enough to rebuild every 50-100 steps
        sim = Simulation(m, CZM, dt=2e-10, margin=9e-6)
        for _ in range(calls):
            sim.run(400 // calls)
        states.append((m.body_q.copy(), m.body_v.copy(), sim.work.copy(), sim.rebuilds))
    (q1, v1, w1, r1), (q2, v2, w2, r2) = states
    assert r1 == r2 > 2
    np.testing.assert_array_equal(q1, q2)
    np.testing.assert_array_equal(v1, v2)
    np.testing.assert_array_equal(w1, w2)


@pytest.mark.parametrize("periodic", [False, True])
def test_the_broad_phase_of_a_blown_up_state_finds_nothing_instead_of_failing(periodic):
    """A vertex at infinity made the grid's box infinite: ``int()`` of it sized the cell
    lists (INT64_MIN on a CPU: an allocation error; saturated on a GPU); a node at infinity
    indexed a cell far outside them.  In such a state (a blown-up run, which the next
    history row names) a vertex at NaN or infinity now drops its own segments only, a
    node there its own pairs only, and a box too large for a grid pairs nothing."""
    from labquake.solver.contact._kernels import broad_phase

    m = assembly(4, 4, seed=3)
    sim = Simulation(m, CZM, dt=1e-10)
    sim._update_points()
    period = 4 * D if periodic else 0.0
    cap = 20 * sim.node_pos.shape[0]

    def pairs(vert_pos, node_pos):
        out = [np.zeros(cap, np.int64) for _ in range(3)] + [np.zeros(cap), np.zeros(cap)]
        n = broad_phase(node_pos, m.node_body, vert_pos, m.seg_a, m.seg_b, m.seg_body,
                        0.1 * D, 0.8 * D, *out, period)  # fmt: skip
        return set(zip(out[0][:n].tolist(), out[2][:n].tolist(), strict=True))

    whole = pairs(sim.vert_pos, sim.node_pos)
    assert len(whole) > 2 * m.n_bodies
    v = int(m.seg_a[sorted(whole)[len(whole) // 2][1]])  # a vertex of a paired segment
    lost = {(n, s) for n, s in whole if v in (m.seg_a[s], m.seg_b[s])}
    assert lost
    for value in (np.inf, -np.inf, np.nan):
        for axis in (0, 1):
            vert = sim.vert_pos.copy()
            vert[v, axis] = value
            assert pairs(vert, sim.node_pos) == whole - lost, (value, axis)
    vert = sim.vert_pos.copy()
    vert[v, 1] = 1e300  # finite, but no grid spans it
    assert pairs(vert, sim.node_pos) == set()
    assert pairs(np.full_like(sim.vert_pos, np.nan), sim.node_pos) == set()  # no box at all
    from labquake.solver.contact._kernels import cell_grid

    assert cell_grid(np.inf, -np.inf, np.inf, -np.inf, 0.1, 1.0, period)[2:4] == (0, 0)
    node = sim.node_pos.copy()
    node[5] = (np.inf, 0.0)
    assert pairs(sim.vert_pos, node) == {(n, s) for n, s in whole if n != 5}


def _small_shear():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parent))
    import _cuda_contact_check as check

    return check._small_shear()


def test_station_buffers_left_full_are_refused_not_written_past():
    """A sampler whose ``on_full`` does not empty it (the default does nothing) had the
    next samples written past the buffers' end: memory overwritten, then an IndexError
    with a garbage size.  Now the run stops there, saying what ``on_full`` must do."""
    from labquake.solver.output.stations import StationSampler, build_stations

    run = _small_shear()
    sim, m = run.sim, run.model
    stations = build_stations(m, run.lower, run.upper, run.geometry["origin"], 0.0,
                              run.spec.grain_size)  # fmt: skip
    sim.sampler = StationSampler(stations, 1, float(m.period), 4)
    with pytest.raises(ValueError, match=r"the station buffers are full \(4 rows\) and their "
                                         r"on_full left them so"):  # fmt: skip
        sim.run(6)
    assert sim.sampler.count[0] == 4 and sim.steps == 4
    with pytest.raises(ValueError, match="station buffers are full"):
        sim.run(1)  # full already: refused before any step
    assert sim.steps == 4
    sim.sampler.on_full = lambda: sim.sampler.count.__setitem__(0, 0)
    sim.run(6)
    assert sim.steps == 10 and sim.sampler.count[0] == 2


def test_a_position_that_is_not_finite_stops_the_run_at_once_naming_it():
    """``max(m, d)`` dropped a NaN displacement, so no rebuild and no check came: the NaN
    spread to every body before the history row a thousand steps later said "non-finite"
    without naming one."""
    from labquake.solver.integration.dynamics import NonFiniteState

    m = assembly(4, 4, seed=2)
    sim = Simulation(m, CZM, dt=1e-10)
    perturb(m, 0.05, seed=5)
    sim.run(5)
    m.body_q[7, 0] = np.nan
    with pytest.raises(NonFiniteState, match=r"non-finite positions at t = .* \(step 6\): "
                                             r"\d+ bodies \(first \[.*7.*\]\).*lower the "
                                             r"scene's time_step"):  # fmt: skip
        sim.run(500)
    assert sim.steps == 6  # the step that met it, not 500
    from labquake.solver.integration._dynamics_kernels import larger_displacement

    assert np.isnan(larger_displacement(1.0, np.nan)) and np.isnan(larger_displacement(np.nan, 1.0))
    assert larger_displacement(1.0, 2.0) == 2.0


def test_a_body_thrown_far_out_is_named_before_the_search_grid_takes_the_memory():
    """One grain at 100 m made the broad phase's cell grid ~1e13 cells: a MemoryError
    naming nothing (at 1 m, 2.7 GB)."""
    m = assembly(4, 4, seed=2)
    sim = Simulation(m, CZM, dt=1e-10)
    m.body_q[3, :2] += 100.0
    sim._update_points()
    with pytest.raises(RuntimeError, match=r"the contact search's grid would have [0-9.e+]+ "
                                           r"cells .*vertex \d+ \(body 3\) is at \(100, 100\) "
                                           r"m"):  # fmt: skip
        sim._rebuild()
