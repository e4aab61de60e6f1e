"""The CUDA contact and finite-element kernels: the CPU kernels' bits under numba's CUDA
simulator, PTX for a real device where the CUDA compiler is installed, and the incidences
they gather through.

The simulator runs in a subprocess (it replaces numba's CUDA module, so it must be chosen
before that is first imported); ``tests/_cuda_contact_check.py`` does the comparisons.
"""

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

CHECK = Path(__file__).with_name("_cuda_contact_check.py")


def _run(mode, **env):
    proc = subprocess.run(
        [sys.executable, str(CHECK), mode], capture_output=True, text=True, timeout=900,
        env={**os.environ, **env}, cwd=CHECK.parents[1],
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def simulated():
    return _run("simulate", NUMBA_ENABLE_CUDASIM="1")


def test_the_simulator_ran(simulated):
    assert simulated["simulator"] is True


def test_cuda_contacts_give_the_serial_bits_step_after_step(simulated):
    """Forces on nodes and vertices (after the node scatter), energies, every state array
    and the split-damping rows equal the serial kernel's bit for bit, on bonded grains
    alone and with rigid plates (CZM and wall laws), with and without the energies."""
    laws = set()
    for case in simulated["cases"]:
        laws |= set(case["laws"])
        for step in case["steps"]:
            assert all(step["bitwise"].values()), step
            assert step["stuck"][0] == step["stuck"][1]
            assert step["nonzero_vert_f"] > 0
    assert {0, 1} <= laws
    # a step whose first try failed before its segment counts (out of device memory) gives
    # the same bits when tried again on the same scratch
    assert any(step["retried"] for case in simulated["cases"] for step in case["steps"])


def test_the_comparison_covers_walks_and_broken_bonds(simulated):
    """Contacts change segment between steps (the per-step segment lists are exercised)
    and bonds are lost (the lost-contact branch)."""
    steps = [s for case in simulated["cases"] for s in case["steps"]]
    assert sum(s["segments_changed"] for s in steps) >= 5
    assert max(s["lost"] for s in steps) > 0


@pytest.mark.parametrize("kinematics", ["small strain", "co-rotational"])
def test_cuda_finite_elements_give_the_cpu_bits(simulated, kinematics):
    """Elastic and Rayleigh forces accumulated onto non-zero arrays equal the CPU kernel's
    bit for bit (half the elements damped, a 0.7 rad rotation in the co-rotational case);
    the strain energy, summed by blocks, agrees to rounding."""
    case = simulated["fem"][kinematics == "co-rotational"]
    assert case["corot"] is (kinematics == "co-rotational")
    assert all(case["bitwise"].values()) and case["elements"] > 20
    assert case["energy"] > 0.0 and case["energy_rel"] <= 1e-14


def test_the_whole_force_pass_gives_the_cpu_bits_by_category(simulated):
    """Contacts (elastic and damping), pressure, global damping, elements (elastic and
    Rayleigh) and absorbing forces on bodies and points, the bond energies and the
    contacts' state equal the CPU's ``compute_forces`` bit for bit (the strips are zero in
    this model: their kernel is compiled but not compared)."""
    for step in simulated["forces"]:
        assert step["laws"] == [0, 3] and step["pressure_segments"] > 0
        assert all(step["categories_bitwise"]), step
        assert sum(step["nonzero_categories"]) == 7
        assert step["acc_bond_bitwise"] and step["state_bitwise"]
        assert step["acc_max_rel"] <= 1e-14


@pytest.mark.parametrize("case", ["rebuilds", "batched", "shear", "batched_shear"])
def test_the_device_time_loop_is_the_cpu_run_bit_for_bit(simulated, case):
    """``Simulation.device = "cuda"`` gives the CPU run's positions, velocities, forces,
    work by category, contact states, recorded energies and station samples bit for bit:
    with pressure and global damping through a rebuild at every step (rebuilds; batched:
    with four steps queued per read of the device, so that steps are queued past the
    halts), and with the servo, rigid plate, absorbing layers and stations through a full
    buffer (shear; batched_shear: through a rebuild at every step, four steps a read), the
    stations' walk starts on the upper chain included."""
    r = simulated["steps"][case]
    assert r["steps"][0] == r["steps"][1] and r["rebuilds"][0] == r["rebuilds"][1]
    assert all(r["bitwise"].values()), r
    if "shear" in case:
        assert r["servo_points"] > 0 and r["samples_flushed"] == [1, 1]
        assert r["walks_moved"] > 0  # the stations' walk starts, moved, came back
    if case != "shear":
        assert r["rebuilds"][0] >= r["steps"][0]
    if case.startswith("batched"):
        assert r["device_reads"]["idle"] > 0


def test_the_device_sums_by_groups_of_blocks_give_the_cpu_bits(simulated):
    """Over several groups of SUM_GROUP blocks (a thread block each), the contacts'
    energies and the step's work equal the CPU's two-level sums bit for bit; the energies'
    blocks in one running sum would give other bits, so the order is what is checked."""
    energy, work = simulated["sums"]["energy"], simulated["sums"]["work"]
    assert energy["groups"] >= 3 and work["groups"] >= 3
    assert energy["bitwise"] and energy["hits"] and energy["flat_differs"]
    assert work["bitwise"] and work["velocities"] and work["total_forces"]


def test_the_device_prefix_sums_are_numpy_s_in_one_block_and_in_tiles(simulated):
    """Lists' pointers (segment lists at each step, cell and candidate lists at each
    rebuild) from counts: one block up to ONE_BLOCK_SCAN entries, tiles beyond (the
    simulator's tiles are small, so that both run), about every tile edge."""
    scans = simulated["scans"]
    assert {s["tiled"] for s in scans} == {True, False}
    for s in scans:
        assert s["ptr"] and s["fill"] and s["count"], s


def test_rigid_groups_longer_than_a_thread_block_give_the_cpu_bits(simulated):
    """A rigid plate's points (more than a thread block of them: read a block at a time,
    summed in the points' order by one thread) move as the CPU's ``rigid_groups`` moves
    them, by the first kick's launch and the step's close; in the reverse order the sums
    give other bits, so the order is what is checked."""
    rigid = simulated["sums"]["rigid"]
    assert max(rigid["sizes"]) > 3 * rigid["threads"]
    assert rigid["bitwise"] and all(rigid["bitwise"].values()), rigid["bitwise"]
    assert len(rigid["bitwise"]) == 3  # two block widths of the loop's launch, the close
    assert rigid["reverse_differs"]


def test_the_servo_gives_the_cpu_bits_over_lists_longer_than_a_block(simulated):
    """The device's servo (a thread block reading the servo points' forces and energy
    changes a block at a time, one thread adding them) sets the velocities and books the
    boundary work as the CPU's ``servo_update``, bit for bit, for lists of 1 to more than
    three blocks, two block widths, in its proportional range (where the velocity is the
    forces' sum, and the first block's forces alone would give another) and capped."""
    servo = simulated["sums"]["servo"]
    assert len(servo) == 4 * 5 and all(servo.values()), servo


def test_the_device_loop_reads_the_device_once_a_batch_of_steps(simulated):
    """The host reads the device once per batch of queued steps, not once a step; where a
    step must rebuild, the steps queued after it are launched and change nothing (the
    batched case above is the CPU run through them)."""
    steps = simulated["steps"]
    batched = steps["batched"]["device_reads"]
    # every step rebuilds: a read for each, and steps queued past the halts
    assert batched["reads"] == steps["batched"]["steps"][1]
    assert batched["idle"] >= 3
    assert batched["queued"] == batched["reads"] + batched["idle"]
    shear = steps["shear"]["device_reads"]
    # nine steps in three calls, one rebuild, the station buffer full once: five reads
    assert shear["queued"] == steps["shear"]["steps"][1] == 9 and shear["idle"] == 0
    assert shear["reads"] <= 5
    # the host's time issuing the batches and waiting at their reads is counted
    for case in ("batched", "shear"):
        r = steps[case]["device_reads"]
        assert r["issue_seconds"] > 0.0 and r["wait_seconds"] > 0.0


def test_the_step_s_launches_are_kept_and_launched_again_with_their_arrays(simulated):
    """Most of a step's launches find their kernel, grid, block and arrays kept
    (``Launcher``) and are launched again with the kept arrays and the new scalars: the
    bitwise runs above are what those launches give (a key by the arrays' shapes instead
    of the arrays makes them fail)."""
    for case in ("shear", "batched_shear"):
        launches = simulated["steps"][case]["launches"]
        assert launches["hits"] > launches["misses"] > 0, launches
        assert launches["prepared"] is False  # (the simulator: the kernels' normal path)


def test_the_launch_probe_queues_its_batches_and_gives_the_loop_back_its_own(simulated):
    """The device bench's launch probe: two steps queued in its batches, the host's
    seconds per step issuing them and waiting for the device (under the simulator the
    launches run as they are issued, so the issuing is nearly all of it), and the
    stepper's own batch rule back after it."""
    p = simulated["steps"]["launch_probe"]
    assert p["queued"] == 2 and p["steps"] == 3 and p["batch_after"] is None
    assert p["issue_seconds_per_step"] > 0.0 and p["wait_seconds_per_step"] >= 0.0
    assert p["launch_bound"] is True


def test_the_device_bench_table_names_the_launch_probes():
    """``format_bench_device`` on a result of the device bench's keys (the table is
    printed on a device only): the launch probes' lines, with and without the S45."""
    from labquake.solver.tools.bench import DEVICE_GOALS, format_bench_device

    probe = {"issue_seconds_per_step": 1.2e-4, "wait_seconds_per_step": 3e-6,
             "launch_bound": True}  # fmt: skip
    r = {"device_name": "H100", "machine": "host", "quick": True, "goals": dict(DEVICE_GOALS),
         "device_step_seconds": {1000: 1.3e-4, 10_000: 1.4e-4},
         "device_call_seconds": {1000: 2e-3, 10_000: 9e-3},
         "cpu_step_seconds": {1000: 2e-3, 10_000: 2e-2}, "speedup": {1000: 15.4, 10_000: 143},
         "contact_updates_per_s": 5e8, "step_per_grain_spread": 0.083,
         "device_bytes_per_grain": 5000.0,
         "agreement": {1000: {"position_max_rel": 1e-15, "velocity_max_rel": 2e-13}},
         "launch_probe": probe, "s45_projected_hours": None}  # fmt: skip
    text = format_bench_device(r)
    assert "host s/step issuing, waiting    0.00012, 3e-06  (bound by the launches)" in text
    assert "S45 host" not in text and "S45 projected" not in text
    r.update(s45_projected_hours=2.5, s45_device_gigabytes=3.1, s45_reads_per_step=0.05,
             s45_idle_fraction=0.01,
             s45_launch_probe={**probe, "wait_seconds_per_step": 1e-3, "launch_bound": False})
    text = format_bench_device(r)
    assert "S45 host s/step issuing, waiting    0.00012, 0.001  (the device the bound)" in text
    assert "S45 projected wall time [h]       2.50  (goal <= 2.0)" in text


@pytest.mark.parametrize("case", ["initial", "fresh", "drop", "retain"])
def test_the_device_rebuild_is_the_cpu_list_bit_for_bit(simulated, case):
    """Every field of the rebuilt list, its counts, the lost contacts left out, the node
    ranges and the bonds' damage per node equal the CPU's: the first bonded list (plates
    and grains), fresh pairs of a perturbed periodic assembly, lost contacts left out past
    a drop gap, and live contacts kept unseen at a margin too small to find them."""
    r = next(c for c in simulated["rebuild"] if c["case"] == case)
    assert r["n"][0] == r["n"][1] and r["n"][0] > 0
    assert all(r["fields"].values()), r["fields"]
    assert r["report"][0] == r["report"][1]
    assert r["dropped_same"] and r["dropped_live"] == 0
    assert r["node_ranges"] and r["bond_damage"]
    _, new, retained, dropped = r["report"][0]
    # each case exercises what it names
    assert {"initial": r["bonded"] > 20, "fresh": new > 10, "drop": dropped > 10,
            "retain": retained > 100}[case]  # fmt: skip


@pytest.mark.parametrize("case", ["plates", "continua", "membrane"])
def test_the_device_step_bound_is_the_cpu_bound_bit_for_bit(simulated, case):
    """The Gershgorin step bound checked after each rebuild, measured on the device, is the
    CPU's ``critical_time_step`` bit for bit: rigid grains and plates (CZM and wall
    contacts, lost bonds skipped), a grain layer between co-rotational continua (element and
    absorbing rows, ties), a membrane-confined sample (strips)."""
    r = next(c for c in simulated["step_bound"] if c["case"] == case)
    assert r["bitwise"], r
    assert 0.0 < r["cpu"] < 1e-6 and r["contacts"] > 100 and r["lost"] > 0
    assert {"plates": r["bodies"] > 20, "continua": r["elements"] > 50,
            "membrane": r["springs"] > 20}[case]  # fmt: skip


def test_a_device_run_refused_by_its_step_check_leaves_the_host_where_the_cpu_s_is(
    simulated,
):
    """A step above the critical one, refused at the first rebuild's check on both
    targets: the same error, and the device's run leaves the host at the state it was
    refused at (positions, velocities, contacts, work), the CPU's bits."""
    r = simulated["steps"]["raises"]
    assert r["errors"][0] is not None and r["errors"] == [r["errors"][0]] * 2, r["errors"]
    assert r["steps"][0] == r["steps"][1] >= 1 and r["rebuilds"][0] == r["rebuilds"][1]
    assert all(r["bitwise"].values()), r


def test_a_position_that_is_not_finite_stops_the_device_run_as_the_cpu_run(simulated):
    """A NaN position: the device's displacement check halts the stretch at the step that
    meets it (a NaN maximum compares false to the rebuild distance, so it halted nothing),
    and the host raises the CPU's error from the state it gets back."""
    r = simulated["steps"]["nan"]
    assert r["errors"][0] is not None and r["errors"] == [r["errors"][0]] * 2, r["errors"]
    assert "non-finite positions" in r["errors"][0] and r["steps"] == [3, 3], r


def test_a_body_thrown_far_out_is_named_by_the_device_rebuild_as_by_the_cpu_s(simulated):
    """The device rebuild sized its cell grid from the vertices' box whatever its size:
    one grain 10 km out of the small periodic assembly asked for 2.5e9 cells.  It refuses
    as the CPU does, naming the vertex and its body."""
    r = simulated["steps"]["thrown"]
    assert r["errors"][0] is not None and r["errors"] == [r["errors"][0]] * 2, r["errors"]
    assert r["errors"][0].startswith("RuntimeError: the contact search's grid would have")
    assert "(body 3) is at" in r["errors"][0], r["errors"][0]


def test_a_device_run_of_rigid_bodies_alone_is_the_cpu_run(simulated):
    """Grains and plates with no deformable point (the displacement test's points part
    empty), through rebuilds: the CPU's steps, rebuilds, motion, contacts and work."""
    r = simulated["steps"]["grains"]
    assert r["points"] == 0 and r["steps"] == [6, 6]
    assert r["rebuilds"][0] == r["rebuilds"][1] >= 5
    assert all(r["bitwise"].values()), r


def test_simulation_device_refuses_what_it_cannot_run():
    sys.path.insert(0, str(CHECK.parent))
    import _cuda_contact_check as check

    _, sim = check.assembly(3, 2, False)
    with pytest.raises(ValueError, match=r"device is 'gpu'; expected one of 'cpu', 'cuda'"):
        sim.device = "gpu"
    if not _gpu_present():
        with pytest.raises(ValueError, match="numba finds no CUDA device"):
            sim.device = "cuda"
    sim.damping = "split"
    with pytest.raises(ValueError, match="device 'cuda' needs damping 'explicit'"):
        sim.device = "cuda"
    assert sim.device == "cpu"


def test_scene_device_key_is_checked():
    from labquake.solver.experiments.shear import ShearSpec

    with pytest.raises(ValueError, match="shear device is 'tpu'"):
        ShearSpec(device="tpu")
    with pytest.raises(ValueError, match="needs damping 'explicit'"):
        ShearSpec(device="cuda", damping="split")


def _has_cuda_compiler():
    if importlib.util.find_spec("numba_cuda") is None:
        return False
    try:
        from numba.cuda.cudadrv import nvvm

        return bool(nvvm.is_available())
    except Exception:  # no libNVVM: numba-cuda installed without the toolkit
        return False


@pytest.mark.skipif(not _has_cuda_compiler(), reason="numba-cuda with the CUDA compiler")
def test_every_cuda_kernel_compiles_for_a_device():
    """Every kernel of the step — the per-contact update (walk, laws, damping), the
    elements, the gathers, the time loop's kicks, work, servo and station sampling, the
    contact rebuild and the step bound (the CPU's functions compiled for the device) —
    compiles for sm_90 with the argument types of a real call: no device is needed, only
    the compiler.  Where the toolkit's assembler is installed too, each kernel fits the
    block it is launched with on sm_90 (registers × threads within the 65 536 registers of
    a block, static shared memory within 48 KiB) and spills no register to local memory."""
    out = _run("ptx")
    sizes = out["ptx_bytes"]
    assert len(sizes) == 63 and min(sizes.values()) > 1000
    resources = out["resources"]
    if resources is None:
        return
    assert set(resources) == set(sizes)
    # the largest blocks: the one-block prefix sums and the tiles of the long ones; every
    # other launch has <= 128 threads
    widest = {"contact._block_scan": 1024, "contact._tile_totals": 256,
              "contact._tile_pointers": 256}  # fmt: skip
    for name, r in resources.items():
        threads = widest.get(name, 128)
        assert r["registers"] * threads <= 65536, (name, r)
        assert r["shared_bytes"] <= 48 * 1024 and r["spill_bytes"] == 0, (name, r)


def _gpu_present():
    if os.environ.get("NUMBA_ENABLE_CUDASIM") == "1":
        return False
    try:
        from numba import cuda

        return bool(cuda.is_available())
    except Exception:
        return False


@pytest.mark.gpu
@pytest.mark.skipif(not _gpu_present(), reason="needs a CUDA device")
def test_on_a_device_the_forces_agree_to_1e_12_and_repeat_bitwise():
    sys.path.insert(0, str(CHECK.parent))
    import _cuda_contact_check as check

    from labquake.solver.contact._cuda_kernels import contact_forces_device

    _, sim = check.assembly(12, 8, True)
    m = sim.model
    ref = check._cpu(sim, [a.copy() for a in sim.contacts.kernel_arrays()], np.zeros((0, 4)), True)
    runs = []
    for _ in range(2):
        state = [a.copy() for a in sim.contacts.kernel_arrays()]
        runs.append(check._call(contact_forces_device, sim, state, np.zeros((0, 4)), True,
                                (sim.node_va, sim.node_vb, m.node_xi)))  # fmt: skip
    for k in (1, 2):
        assert np.array_equal(runs[0][k], runs[1][k])
        assert check._max_rel(ref[k], runs[0][k]) < 1e-12


def _relative(a, b):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return float(np.abs(a - b).max(initial=0.0) / max(np.abs(a).max(initial=0.0), 1e-300))


@pytest.mark.gpu
@pytest.mark.skipif(not _gpu_present(), reason="needs a CUDA device")
def test_on_a_device_the_rebuild_finds_the_cpu_list_and_repeats_bitwise():
    """The device's rebuild of a perturbed periodic assembly (fresh pairs, lost contacts
    left out) holds the CPU's pairs with their laws and flags, its gaps within 1e-12 of
    the CPU's (the device's fused multiply-adds), and two rebuilds are the same bits."""
    sys.path.insert(0, str(CHECK.parent))
    import _cuda_contact_check as check
    from numba import cuda

    from labquake.solver.contact._cuda_rebuild import DeviceHistory, DeviceRebuild
    from labquake.solver.contact.history import rebuild_contacts

    run = check._small_shear()
    sim, m = run.sim, run.model
    m.body_q[:, :2] += np.random.default_rng(1).normal(scale=1e-6, size=(m.n_bodies, 2))
    sim._update_points()
    gap = 0.2 * sim.margin
    cpu, rep = rebuild_contacts(sim.contacts, m, sim.node_pos, sim.vert_pos, sim.margin,
                                sim.czm.delta_lim, drop_gap=gap, convex=sim._convex)  # fmt: skip
    lists = []
    for _ in range(2):
        new, drep = DeviceRebuild(m, sim._convex).rebuild(
            DeviceHistory.from_host(sim.contacts), cuda.to_device(sim.node_pos),
            cuda.to_device(sim.vert_pos), sim.margin, sim.czm.delta_lim, drop_gap=gap,
        )  # fmt: skip
        lists.append(new.to_host())
        assert [drep["found"], drep["new"], drep["dropped_lost"]] == [rep.found, rep.new,
                                                                     rep.dropped_lost]
    got = lists[0]
    assert got.n == cpu.n > 100 and rep.new > 10 and rep.dropped_lost > 10
    n = cpu.n
    for name in ("node", "body", "seg", "lost", "law", "bonded"):
        assert np.array_equal(getattr(got, name)[:n], getattr(cpu, name)[:n]), name
    for name in ("t", "dn", "w", "shift", "damage", "dmax"):
        assert _relative(getattr(cpu, name)[:n], getattr(got, name)[:n]) <= 1e-12, name
    for name in ("node", "seg", "t", "dn", "law"):
        assert np.array_equal(getattr(lists[0], name)[:n], getattr(lists[1], name)[:n])


@pytest.mark.gpu
@pytest.mark.skipif(not _gpu_present(), reason="needs a CUDA device")
def test_on_a_device_a_run_through_rebuilds_follows_the_cpu_and_repeats_bitwise():
    """Twenty steps of the small shear assembly with its grains thrown (a rebuild every
    step or two, on the device): the same steps and rebuilds as the CPU, positions within
    1e-9 of the CPU's, and two device runs the same bits."""
    sys.path.insert(0, str(CHECK.parent))
    import _cuda_contact_check as check

    from labquake.solver.experiments.shear import ShearSpec

    def build(device):
        run = check._small_shear(device, contact_margin=1.02 * ShearSpec().czm.delta_loss)
        sim, m = check._loaded(run)
        m.body_v[:, :2] += np.random.default_rng(2).normal(scale=30.0, size=(m.n_bodies, 2))
        sim.run(20)
        return sim, m

    (a, ma), (b, mb), (c, mc) = build("cpu"), build("cuda"), build("cuda")
    assert a.steps == b.steps == 20 and a.rebuilds == b.rebuilds >= 10
    assert _relative(ma.body_q[:, :2], mb.body_q[:, :2]) <= 1e-9
    assert _relative(ma.point_q, mb.point_q) <= 1e-9
    assert b.contacts.n == a.contacts.n
    assert np.array_equal(mb.body_q, mc.body_q) and np.array_equal(mb.point_q, mc.point_q)
    assert np.array_equal(b.work, c.work)


@pytest.mark.gpu
@pytest.mark.skipif(not _gpu_present(), reason="needs a CUDA device")
def test_on_a_device_the_prepared_launches_give_the_normal_launches_bits():
    """The loop's launches with their arguments prepared once (its ``Launcher``s: the
    step's, the rebuild's, the step bound's) give the bits of the same run launched
    through numba-cuda's normal path: twenty steps of the small shear assembly, its grains
    thrown, its stations sampled and its energies recorded at every step; and the prepared
    path is the one taken."""
    sys.path.insert(0, str(CHECK.parent))
    import _cuda_contact_check as check

    from labquake.solver.output.stations import StationSampler, build_stations

    def build(prepared):
        run = check._small_shear("cuda")
        sim, m = check._loaded(run)
        stations = build_stations(m, run.lower, run.upper, run.geometry["origin"], 0.0,
                                  run.spec.grain_size)  # fmt: skip
        sim.sampler = StationSampler(stations, 1, float(m.period), 64, on_full=lambda: None)
        m.body_v[:, :2] += np.random.default_rng(2).normal(scale=30.0, size=(m.n_bodies, 2))
        stepper = sim._device_stepper()
        for launcher in stepper.launchers:
            launcher.prepared = prepared
        energy = sim.run(20, record_energy=True)
        samples = [a.copy() for a in sim.sampler.kernel_arrays()[14:22]]
        return sim, m, stepper.launchers[0], energy, samples

    (a, ma, la, ea, sa), (b, mb, lb, eb, sb) = build(True), build(False)
    assert la.prepared and la.prepared_entries > 10 and la.hits > 0
    assert not lb.prepared and lb.prepared_entries == 0
    assert a.steps == b.steps == 20 and a.rebuilds == b.rebuilds
    assert np.array_equal(ma.body_q, mb.body_q) and np.array_equal(ma.point_q, mb.point_q)
    assert np.array_equal(ma.body_v, mb.body_v) and np.array_equal(a.work, b.work)
    assert np.array_equal(ea, eb)
    assert all(np.array_equal(x, y, equal_nan=True) for x, y in zip(sa, sb, strict=True))


class _Recorder:
    """A kernel that records each launch's configuration and arguments."""

    def __init__(self):
        self.calls = []

    def __getitem__(self, config):
        return lambda *args: self.calls.append((config, args))


class _Array:
    __cuda_memory__ = True


def test_a_launcher_keeps_a_launch_by_its_kernel_grid_block_and_arrays():
    """``Launcher`` (no device needed: its kept launches go through the kernel's own
    launch here): the same kernel, grid, block and arrays is a kept launch, given the new
    scalars; another array, grid or scalar type is not; a kept array freed makes its
    launch new even where another array takes its address; the oldest launch goes first
    past the capacity."""
    import gc

    from labquake.solver.contact._cuda_launch import Launcher

    k = _Recorder()
    launch = Launcher(capacity=3)
    launch.prepared = False  # (the kept launches through the kernel's own launch)
    a, b = _Array(), _Array()
    launch(k, 4, 32, a, b, 1, 0.5)
    launch(k, 4, 32, a, b, 2, 0.25)
    assert (launch.misses, launch.hits) == (1, 1)
    assert k.calls[-1] == ((4, 32), (a, b, 2, 0.25))  # the kept arrays, the new scalars
    launch(k, 4, 32, b, a, 1, 0.5)  # other arrays in those places
    launch(k, 8, 32, a, b, 1, 0.5)  # another grid
    launch(k, 4, 32, a, b, True, 0.5)  # a flag where an integer was
    assert (launch.misses, launch.hits) == (4, 1)
    # past the capacity of 3 the first launch has gone: new again
    launch(k, 4, 32, a, b, 1, 0.5)
    assert (launch.misses, launch.hits) == (5, 1)
    # a kept array freed: a launch with another array at its address is a new one (the
    # address taken over made certain: the freed array's entry filed under d's address)
    c = _Array()
    launch(k, 1, 32, c)
    entry = launch._entries.pop((id(k), 1, 32, id(c)))
    k.calls.clear()  # (the recorder's reference to c)
    del c
    gc.collect()
    d = _Array()
    launch._entries[(id(k), 1, 32, id(d))] = entry
    launch(k, 1, 32, d)
    assert (launch.misses, launch.hits) == (7, 1) and k.calls[-1] == ((1, 32), (d,))
    # an argument without weak references is launched, never kept
    launch(k, 1, 32, d, (1, 2))
    launch(k, 1, 32, d, (1, 2))
    assert launch.misses == 9 and k.calls[-1] == ((1, 32), (d, (1, 2)))


@pytest.mark.skipif(importlib.util.find_spec("numba_cuda") is None
                    or os.environ.get("NUMBA_ENABLE_CUDASIM") == "1",
                    reason="numba-cuda (no device needed)")  # fmt: skip
def test_a_prepared_launch_gives_the_driver_what_numba_cuda_s_launch_gives(monkeypatch):
    """Where numba-cuda is installed (no device needed): a kept launch hands
    ``cuda.core``'s launch the stream, grid, block, shared memory, cooperative flag, kernel
    and argument values that numba-cuda's own ``_Kernel.launch`` hands it for the same
    arguments, for grids and blocks given as integers and tuples and new scalars of every
    kind at each launch (the driver's launch replaced by a recorder; the compiled kernel
    a ``_Kernel`` with its compiled code left out)."""
    import ctypes

    from numba.cuda import dispatcher, types
    from numba.cuda.cudadrv import driver
    from numba.cuda.errors import normalize_kernel_dimensions

    seen = []

    def recorded(stream, config, kernel, *values):
        seen.append((int(stream.handle), tuple(config.grid), tuple(config.block),
                     config.shmem_size, config.is_cooperative, kernel,
                     [(type(v).__name__, v.value if isinstance(v, ctypes._SimpleCData) else v)
                      for v in values]))  # fmt: skip

    monkeypatch.setattr(dispatcher, "launch", recorded)
    from labquake.solver.contact._cuda_launch import Launcher

    class Layout:
        def __init__(self, strides):
            self.strides_in_bytes = strides

    class Device:  # what numba-cuda reads of one of its device arrays
        __cuda_memory__ = True

        def __init__(self, n, ptr):
            self.shape, self.ndim, self.size, self.ptr = (n,), 1, n, ptr
            self.dtype, self._layout = np.dtype(np.float64), Layout((8,))
            self._strided_memory_view_shim = self

    array = types.Array(types.float64, 1, "C")
    argtypes = (array, types.int64, types.float64, array, types.boolean, types.float32,
                types.int32)  # fmt: skip
    compiled = dispatcher._Kernel.__new__(dispatcher._Kernel)
    compiled.extensions, compiled.debug, compiled.cooperative = [], False, False

    class Code:
        def get_cufunc(self):
            return type("CuFunction", (), {"kernel": "the kernel"})()

    compiled._codelibrary = Code()
    type(compiled).argument_types = property(lambda self: argtypes)

    class Kernel:  # what the Launcher uses of a dispatcher; numba's own launch behind it
        def __init__(self):
            self.overloads = {argtypes: compiled}

        def typeof_pyval(self, v):
            return array if isinstance(v, Device) else {
                int: types.int64, float: types.float64, bool: types.boolean,
                np.float32: types.float32, np.int32: types.int32}[type(v)]  # fmt: skip

        def __getitem__(self, config):
            grid, block = normalize_kernel_dimensions(*config)
            return lambda *args: compiled.launch(args, grid, block,
                                                 driver._to_core_stream(0), 0)  # fmt: skip

    kernel, launch = Kernel(), Launcher()
    assert launch.prepared
    a, b = Device(10, 4096), Device(20, 8192)
    calls = [(a, 1, 0.5, b, True, np.float32(1.5), np.int32(3)),
             (a, 7, -2.25, b, False, np.float32(2.5), np.int32(-4)),
             (a, 2**40, 1e300, b, True, np.float32(-0.0), np.int32(9))]  # fmt: skip
    for grid, block in ((3, 128), ((3,), (128,)), ((2, 2), (8, 8))):
        for args in calls:
            seen.clear()
            kernel[grid, block](*args)
            launch(kernel, grid, block, *args)
            assert len(seen) == 2 and seen[0] == seen[1], seen
    assert launch.hits == 6 and launch.prepared_entries == 3


# -- the incidences, against slow references -------------------------------------------


def test_contact_incidence_lists_each_vertex_segments_and_nodes_in_order():
    from labquake.solver.contact._cuda_kernels import contact_incidence

    rng = np.random.default_rng(0)
    n_vert, n_seg, n_nodes = 30, 40, 25
    seg_a = rng.integers(0, n_vert, n_seg)
    seg_b = (seg_a + 1 + rng.integers(0, n_vert - 1, n_seg)) % n_vert
    node_va = rng.integers(0, n_vert, n_nodes)
    node_vb = (node_va + 1) % n_vert
    inc = contact_incidence(seg_a, seg_b, node_va, node_vb, n_vert)
    for v in range(n_vert):
        lo, hi = inc.vseg_ptr[v], inc.vseg_ptr[v + 1]
        got = sorted(zip(inc.vseg_seg[lo:hi].tolist(), inc.vseg_end[lo:hi].tolist(), strict=True))
        want = sorted([(j, 0) for j in range(n_seg) if seg_a[j] == v]
                      + [(j, 1) for j in range(n_seg) if seg_b[j] == v])  # fmt: skip
        assert got == want
        lo, hi = inc.vnode_ptr[v], inc.vnode_ptr[v + 1]
        got = list(zip(inc.vnode_node[lo:hi].tolist(), inc.vnode_end[lo:hi].tolist(), strict=True))
        want = [(n, e) for n in range(n_nodes) for e, w in ((0, node_va[n]), (1, node_vb[n]))
                if w == v]  # fmt: skip
        assert got == want  # node order, a before b: the serial scatter's order


def test_contact_incidence_refuses_a_vertex_on_too_many_segments():
    from labquake.solver.contact._cuda_kernels import contact_incidence

    seg_a = np.zeros(9, np.int64)
    seg_b = np.arange(1, 10)
    with pytest.raises(ValueError, match="vertex 0 ends 9 segments"):
        contact_incidence(seg_a, seg_b, np.zeros(0, np.int64), np.zeros(0, np.int64), 10)


def test_node_ranges_are_the_sorted_list_ranges_and_refuse_an_unsorted_list():
    from labquake.solver.contact._cuda_kernels import node_ranges

    c_node = np.array([0, 0, 2, 2, 2, 5, -7, -7])  # capacity beyond n = 6 ignored
    ptr = node_ranges(c_node, 6, 7)
    assert ptr.tolist() == [0, 2, 2, 5, 5, 5, 6, 6]
    with pytest.raises(ValueError, match="not sorted by node"):
        node_ranges(np.array([1, 0]), 2, 3)


def test_point_incidence_lists_each_point_elements_in_element_order():
    from labquake.solver.continuum._cuda_kernels import point_incidence

    tri = np.random.default_rng(1).integers(0, 12, (40, 3))
    inc = point_incidence(tri, 14)
    for p in range(14):
        lo, hi = inc.ptr[p], inc.ptr[p + 1]
        got = list(zip(inc.el[lo:hi].tolist(), inc.corner[lo:hi].tolist(), strict=True))
        assert got == [(e, k) for e in range(40) for k in range(3) if tri[e, k] == p]


@pytest.mark.skipif(_gpu_present(), reason="a CUDA device is present: the bench would run")
def test_the_device_bench_refuses_to_time_without_a_device(monkeypatch):
    """No device, or the simulator (whose speed means nothing): a clear refusal, not a
    table of meaningless numbers."""
    from labquake.solver.tools.bench import run_bench_device

    with pytest.raises(RuntimeError, match="needs a CUDA device"):
        run_bench_device(quick=True)
    monkeypatch.setenv("NUMBA_ENABLE_CUDASIM", "1")
    with pytest.raises(RuntimeError, match="NUMBA_ENABLE_CUDASIM=1 selects the simulator"):
        run_bench_device(quick=True)


@pytest.mark.skipif(_gpu_present(), reason="a CUDA device is present")
@pytest.mark.parametrize(
    "argv, message",
    [
        (["simulate", "demo", "-o", "{tmp}/x.nc", "--device", "cuda"],
         "device is 'cuda' but numba finds no CUDA device"),
        (["simulate", "demo", "-o", "{tmp}/x.nc", "--device", "cuda", "--set", "device=cpu"],
         "give the device once"),
        (["run", "-o", "{tmp}/r", "--device", "cuda", "--t-end", "40e-6"],
         "device is 'cuda' but numba finds no CUDA device"),
        (["run", "--synthetic", "-o", "{tmp}/r", "--device", "cuda"],
         "--device applies to the simulated demo"),
        (["bench", "--device", "cuda", "--quick"], "--device cuda needs a CUDA device"),
    ],
)  # fmt: skip
def test_the_commands_refuse_a_cuda_device_they_cannot_use(tmp_path, capsys, argv, message):
    """One line, exit status 2, before any work: nothing is written."""
    from labquake.cli import main

    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    with pytest.raises(SystemExit) as exc:
        status = main(argv)
        raise SystemExit(status)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and message in err[0]
    assert list(tmp_path.iterdir()) in ([], [tmp_path / "r"]) and not (tmp_path / "x.nc").exists()
