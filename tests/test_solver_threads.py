"""Thread-count invariance: the parallel contact kernel gives the serial kernel's bits."""

import numba
import numpy as np
import pytest
import xarray as xr

from labquake.solver import load_scene, simulate
from labquake.solver.contact._kernels import ENERGY_BLOCK, SUM_GROUP, contact_forces
from labquake.solver.contact._kernels_parallel import (
    CHUNKS_PER_THREAD,
    REC_ROWS,
    chunk_plan,
    contact_forces_parallel,
    contact_forces_planned,
)
from labquake.solver.contact.czm import CZMParams
from labquake.solver.grains.tessellation import generate_tessellation
from labquake.solver.integration.dynamics import Simulation
from labquake.solver.model import build_model

TWO_THREADS = numba.config.NUMBA_NUM_THREADS >= 2


def _compressed_assembly(nx=14, ny=10):
    """Bonded grains, perturbed so that bonds are loaded, damaged and some broken."""
    d = 100e-6
    model = build_model(generate_tessellation(nx * d, ny * d, d, seed=5), 2700.0, plates=False)
    czm = CZMParams(3.92e15 * 10e-6 / d, 50e6, 10e6, 0.2e-6 * d / 10e-6, 0.4e-6 * d / 10e-6)
    # every lost pair kept: the list these tests' chunk cuts were chosen on
    sim = Simulation(model, czm, 1e-12, lost_drop=None)
    rng = np.random.default_rng(11)
    model.body_q[:, :2] += rng.normal(scale=2 * czm.delta_res, size=(model.n_bodies, 2))
    model.body_v[:, :2] = rng.normal(scale=1.0, size=(model.n_bodies, 2))
    sim._update_points()
    return model, sim


def _plan(c_node, c_body, n, n_jobs):
    """The parallel kernel's chunks, written out: first contact of each chunk (whole energy
    blocks, two chunks per thread), the node a chunk shares with the one before (-1: none),
    the first chunk to reach each body."""
    n_blocks = -(-n // ENERGY_BLOCK)
    n_chunks = max(min(n_blocks, CHUNKS_PER_THREAD * n_jobs), 1)
    start = [min(k * n_blocks // n_chunks * ENERGY_BLOCK, n) for k in range(n_chunks + 1)]
    straddle = [-1] + [
        int(c_node[start[k]]) if start[k] < n and c_node[start[k]] == c_node[start[k] - 1] else -1
        for k in range(1, n_chunks)
    ]
    first = {}
    for k in range(n_chunks):
        for i in range(start[k], start[k + 1]):
            first.setdefault(int(c_body[i]), k)
    return start, straddle, first


def _chunking(c_node, c_body, n, n_jobs):
    """How many chunks, how many start on a node shared with the chunk before, how many
    contacts send their segment side through the scratch (a body reached first by an
    earlier chunk)."""
    start, straddle, first = _plan(c_node, c_body, n, n_jobs)
    kept = sum(first[int(c_body[i])] != k for k in range(len(start) - 1)
               for i in range(start[k], start[k + 1]))  # fmt: skip
    return len(start) - 1, sum(s >= 0 for s in straddle), kept


def test_chunk_plan_is_the_written_out_cut():
    _, sim = _compressed_assembly(48, 30)
    c = sim.contacts
    for n_jobs in (1, 2, 3, 5, 8):
        start, straddle, scratch_start, scratch = chunk_plan(c.node, c.body, c.n, n_jobs)
        ref_start, ref_straddle, ref_first = _plan(c.node, c.body, c.n, n_jobs)
        assert list(start) == ref_start and list(straddle) == ref_straddle
        # each chunk's contacts on bodies an earlier chunk reached first, in order, then -1
        expected, offsets = [], []
        for k in range(len(ref_start) - 1):
            offsets.append(len(expected))
            expected += [i for i in range(ref_start[k], ref_start[k + 1])
                         if ref_first[int(c.body[i])] != k] + [-1]  # fmt: skip
        offsets.append(len(expected))
        assert list(scratch) == expected and list(scratch_start) == offsets
        if n_jobs > 1:
            assert len(expected) > 2 * len(offsets)  # the scratch is used


@pytest.mark.skipif(not TWO_THREADS, reason="one CPU: numba has one thread")
def test_a_simulation_keeps_its_chunk_plan_until_the_contacts_change():
    """The plan is made once per contact list (a pass over all contacts that cost 0.9 ms
    of each S45 step); a rebuild or a restart replaces the list, and a plan of the old
    list would make threads race, so it must be made again."""
    _, sim = _compressed_assembly(20, 12)
    sim.parallel_contacts = True
    before = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        plan = sim._contact_threads()[-4:]
        assert all(a is b for a, b in zip(plan, sim._contact_threads()[-4:], strict=True))
        c = sim.contacts
        for a, b in zip(plan, chunk_plan(c.node, c.body, c.n, 2), strict=True):
            np.testing.assert_array_equal(a, b)
        sim._rebuild()
        assert sim.contacts is not c
        fresh = sim._contact_threads()[-4:]
        assert all(a is not b for a, b in zip(plan, fresh, strict=True))
        c = sim.contacts
        for a, b in zip(fresh, chunk_plan(c.node, c.body, c.n, 2), strict=True):
            np.testing.assert_array_equal(a, b)
    finally:
        numba.set_num_threads(before)


def _stale_scratch(capacity, n_vertices):
    rng = np.random.default_rng(21)
    rec = rng.normal(size=(REC_ROWS, capacity))
    rec[8:10] = rng.integers(0, n_vertices, size=(2, capacity))
    rec[14] = 1.0
    return rec


@pytest.mark.parametrize("threads", [1, 2])
def test_parallel_contact_kernel_gives_the_serial_bits(threads):
    if threads > numba.config.NUMBA_NUM_THREADS:
        pytest.skip("one CPU: numba has one thread")
    model, sim = _compressed_assembly(48, 30)
    c = sim.contacts
    assert c.n > 2 * SUM_GROUP * ENERGY_BLOCK  # the energies' sums span groups of blocks

    def call(kernel, *extra, n=c.n, split=False):
        state = [a.copy() for a in c.kernel_arrays()]
        out = (np.zeros_like(sim.node_f), np.zeros_like(sim.vert_f), np.zeros_like(sim.acc))
        # split damping: the kernel writes each contact's dashpots (stale rows beforehand)
        c_damp = np.full((c.capacity, 4), np.nan) if split else np.zeros((0, 4))
        stuck = kernel(
            sim.node_pos, sim.node_vel, sim.node_invm, model.node_weight, sim.vert_pos,
            sim.vert_vel, sim.vert_invm, model.seg_a, model.seg_b, model.seg_next,
            model.seg_prev, sim.seg_corner, *state, n, sim.law, c_damp, *out, *extra, True,
        )  # fmt: skip
        return stuck, state, (*out, c_damp[:n])

    def same(reference, result, what):
        assert reference[0] == result[0], what
        for a, b in zip(reference[1] + list(reference[2]), result[1] + list(result[2]),
                        strict=True):  # fmt: skip
            np.testing.assert_array_equal(a, b, err_msg=what)

    serial = call(contact_forces)
    # the chunks as on 1 to 8 threads (more chunks than threads: numba runs them in turn);
    # between them they cut at nodes shared by two chunks and send segment sides to the
    # scratch, the two paths that must keep the serial order
    jobs = (1, 2, 3, 5, 8)
    cuts = [_chunking(c.node, c.body, c.n, n) for n in jobs]
    assert all(k > 1 and kept > 0 for k, _, kept in cuts) and any(s for _, s, _ in cuts)
    # some contacts sent through the scratch carry no force this step: their columns must be
    # marked as empty, not left stale
    scratch = chunk_plan(c.node, c.body, c.n, 5)[3]
    listed = scratch[scratch >= 0]
    idle = (serial[1][6][listed] == 0) & (serial[1][7][listed] == 0)
    assert idle.any() and not idle.all()
    before = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        for n_jobs in jobs:
            # a scratch left over from other steps: stale forces and vertex numbers, so
            # that a column read but not written this step (a contact of the list that
            # sent nothing and was not marked so) changes the forces
            rec = _stale_scratch(c.capacity, sim.vert_f.shape[0])
            parallel = call(contact_forces_parallel, rec, n_jobs)
            same(serial, parallel, f"{n_jobs} chunks of work")
            if n_jobs == 5:  # the idle listed contacts marked their columns empty
                assert (rec[8, : listed.size] == -1.0).sum() == idle.sum()
        # plans the bodies do not force, but valid: every contact after the first chunk in
        # the scratch (one body for all), and lists of less than one or two energy blocks
        one_body = np.zeros_like(c.body)
        for n, bodies, n_jobs in ((c.n, one_body, 2), (c.n, one_body, 8), (100, c.body, 2),
                                  (ENERGY_BLOCK + 1, c.body, 2)):  # fmt: skip
            plan = chunk_plan(c.node, bodies, n, n_jobs)
            rec = _stale_scratch(c.capacity, sim.vert_f.shape[0])
            what = f"{n} contacts, {plan[1].size} chunks"
            same(call(contact_forces, n=n),
                 call(contact_forces_planned, rec, *plan, n_jobs, n=n), what)  # fmt: skip
        # split damping: the dashpots' coefficients and normals instead of their forces
        split = call(contact_forces, split=True)
        same(split, call(contact_forces_parallel, _stale_scratch(c.capacity, sim.vert_f.shape[0]),
                         5, split=True), "split damping, 5 chunks")  # fmt: skip
    finally:
        numba.set_num_threads(before)
    # the perturbation loaded the bonds: the check compares real forces and damage
    assert np.abs(serial[2][0]).max() > 0 and (serial[1][8][: c.n] > 0).any()
    # with split damping the elastic forces, energies and state are the same bits, the
    # damping columns empty, and the dashpots written where the explicit kernel damps
    for a, b in zip(serial[1], split[1], strict=True):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(serial[2][0][:, :2], split[2][0][:, :2])
    np.testing.assert_array_equal(serial[2][1][:, :2], split[2][1][:, :2])
    np.testing.assert_array_equal(serial[2][2], split[2][2])
    assert not split[2][0][:, 2:].any() and not split[2][1][:, 2:].any()
    damped = split[2][3][:, 0] > 0
    assert damped.any() and (~damped).any() and np.isfinite(split[2][3][:, :2]).all()
    assert np.allclose(np.hypot(split[2][3][damped, 2], split[2][3][damped, 3]), 1.0)


@pytest.mark.slow
@pytest.mark.skipif(not TWO_THREADS, reason="one CPU: numba has one thread")
def test_a_fault_run_has_the_same_bits_on_one_and_two_threads(tmp_path):
    scene = load_scene("demo", grain_size=100e-6, t_end=8e-6, isotropic_duration=5e-6,
                       fault_surface="flat", snapshot_interval=2e-6)  # fmt: skip
    from labquake.solver.integration import dynamics

    before = numba.get_num_threads()
    paths = {}
    try:
        # the small scene would stay serial by default (PARALLEL_MIN_CONTACTS): forced on
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(dynamics, "PARALLEL_MIN_CONTACTS", 0)
            for threads in (1, 2):
                numba.set_num_threads(threads)
                paths[threads] = simulate(scene, tmp_path / f"t{threads}.nc", progress=False)
    finally:
        numba.set_num_threads(before)
    for group in (None, "history", "interface", "grains"):
        a = xr.open_dataset(paths[1], engine="h5netcdf", group=group)
        b = xr.open_dataset(paths[2], engine="h5netcdf", group=group)
        assert a.sizes == b.sizes
        for name in a.variables:
            np.testing.assert_array_equal(a[name].values, b[name].values, err_msg=name)


def test_owner_cuts_never_split_a_body_and_balance_the_rest():
    """The ranges of the threaded scatter and gather: contiguous, covering, cut only where
    the owner changes (two ranges writing one body would race), about equal otherwise."""
    from labquake.solver.integration._dynamics_kernels import owner_cuts

    rng = np.random.default_rng(3)
    owner = np.repeat(np.arange(300), rng.integers(1, 12, 300))
    owner = np.concatenate([owner, np.full(400, 300)])  # a continuum: one long run
    for n_jobs in (1, 2, 3, 7):
        cuts = owner_cuts(owner, n_jobs)
        assert cuts[0] == 0 and cuts[-1] == owner.size and (np.diff(cuts) >= 0).all()
        for c in cuts[1:-1]:
            assert 0 < c and (c == owner.size or owner[c] != owner[c - 1])
        if n_jobs == 2:  # the cut lands within one body of the middle
            assert abs(cuts[1] - owner.size // 2) <= 12
    # a run longer than a share: the ranges after it are empty, not overlapping
    cuts = owner_cuts(np.zeros(10, np.int64), 3)
    assert list(cuts) == [0, 10, 10, 10]


def test_threaded_scatter_and_gather_give_the_serial_bits():
    """Node forces to vertices and vertex forces to bodies, in ranges cut between bodies,
    against the serial passes, on random forces (every category and column nonzero)."""
    from labquake.solver.contact._kernels import scatter_node_forces
    from labquake.solver.integration import _dynamics_kernels as K

    model, sim = _compressed_assembly(20, 12)
    rng = np.random.default_rng(8)
    node_f = rng.normal(size=sim.node_f.shape)
    vert_f0 = rng.normal(size=sim.vert_f.shape)

    def serial():
        vf, bf, pf = vert_f0.copy(), np.zeros_like(sim.body_fcat), np.zeros_like(sim.point_fcat)
        scatter_node_forces(sim.node_va, sim.node_vb, model.node_xi, node_f, vf)
        K.gather_contact_forces(model.body_q, model.vert_body, model.vert_point, sim.vert_pos,
                                vf, bf, pf)  # fmt: skip
        return vf, bf, pf

    expected = serial()
    assert np.abs(expected[1]).max() > 0
    for jobs in (1, 2, 3, 8):
        vf, bf, pf = vert_f0.copy(), np.zeros_like(sim.body_fcat), np.zeros_like(sim.point_fcat)
        cuts = [K.owner_cuts(o, jobs) for o in (model.node_body, model.vert_body)]
        K.scatter_and_gather(sim.node_va, sim.node_vb, model.node_xi, node_f, vf, model.body_q,
                             model.vert_body, model.vert_point, sim.vert_pos, bf, pf,
                             *cuts)  # fmt: skip
        for a, b in zip(expected, (vf, bf, pf), strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"{jobs} ranges")


def test_a_model_that_breaks_the_threads_order_runs_serially():
    """thread_safe_model: the grain models pass; a vertex shared by two bodies' segments,
    or nodes out of body order, fail (the threads would race there)."""
    import copy

    from labquake.solver.integration.dynamics import thread_safe_model

    model, _ = _compressed_assembly()
    assert thread_safe_model(model)
    shared = copy.deepcopy(model)
    s = np.flatnonzero(shared.seg_body != shared.seg_body[0])[0]
    shared.seg_a[s] = shared.seg_a[0]  # a vertex of body 0 in another body's segment
    assert not thread_safe_model(shared)
    unsorted = copy.deepcopy(model)
    unsorted.node_body = unsorted.node_body[::-1].copy()
    assert not thread_safe_model(unsorted)


def test_the_threaded_kernels_run_their_prange_loops_on_threads_and_nothing_else():
    """numba's ``parallel=True`` also runs a kernel's array expressions, ``np.zeros`` and
    slice assignments on its threads, in the serial branch (``n_jobs = 0``) too: every step
    of a small run then woke and joined the thread pool, which tripled the demo's time on
    two threads with another process on one of the cores (137 s against 40 s, the same
    bits).  Every solver kernel compiled for threads allows its prange loops only, and a
    kernel written so compiles no parallel region but them."""
    import importlib
    import pkgutil

    import labquake.solver as solver

    threaded = []
    for info in pkgutil.walk_packages(solver.__path__, "labquake.solver."):
        if "cuda" in info.name:
            continue
        module = importlib.import_module(info.name)
        for name, obj in vars(module).items():
            options = getattr(obj, "targetoptions", {}).get("parallel") if isinstance(
                obj, numba.core.registry.CPUDispatcher) else None  # fmt: skip
            if options is None or options is False:
                continue
            if isinstance(options, bool) or isinstance(options, dict):
                pytest.fail(f"{info.name}.{name}: parallel={options!r}; expected "
                            "parallel=PRANGE_ONLY (labquake.solver.contact._kernels)")
            enabled = {k for k, v in options._get_values().items() if v}
            assert enabled == {"enabled", "prange"}, (info.name, name, enabled)
            threaded.append(name)
    assert {"contact_forces_planned", "_work_and_kick", "_zero", "update_vertices",
            "broad_phase_parallel"} <= set(threaded)  # (what the walk must see)

    from labquake.solver.contact._kernels import PRANGE_ONLY

    def body(a, n_jobs):  # a kernel's pattern: a serial branch of array expressions
        part = np.zeros(4)
        if n_jobs == 0:
            a[:] = 0.0
            return part.sum()
        for job in numba.prange(n_jobs):
            a[job] = 1.0
        return part.sum()

    def parfors(options):
        f = numba.njit(parallel=options)(body)
        f(np.ones(8), 0)
        return len(f.get_metadata(f.signatures[0])["parfor_diagnostics"].initial_parfors)

    assert parfors(PRANGE_ONLY) == 1  # the prange alone
    assert parfors(True) > 1  # (np.zeros, the slice, the sum: on the threads as well)
