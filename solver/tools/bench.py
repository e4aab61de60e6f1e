"""``labquake bench``: the solver's speed, measured on this machine, with the goals beside.

One call measures, in the same process (medians of repeats; the machine is shared and
noisy, so only ratios measured in the same run are compared):

* ``contact_updates_per_s``: contacts updated per second by the full step (contacts, their
  law and damping, the integration) on a free bonded assembly of 1e4 grains, one thread,
  and beside it ``bare_updates_per_s``, a bare numba spring kernel on as many pairs (the
  ceiling a contact step could approach; goal: labquake >= 0.25 of it), and
  ``floor_updates_per_s``, the same contacts through the least a node-to-segment contact
  does in labquake's layout (a linear spring along the segment normal, nothing else:
  ``_bench_kernels.segment_springs``, benchmarks/bench_contact_floor.py);
* ``step_seconds``: seconds per step against grain count (1e3, 1e4 and, without
  ``quick``, 1e5 grains; goal: the cost per grain constant within ±20 %), the sizes timed
  in turn, round after round (so that a slow spell of the shared machine cannot fall on one
  size alone and widen the spread);
* ``fem_element_updates_per_s`` (the demo's continua) and ``bytes_per_grain`` (the model
  and simulation arrays of the 1e4-grain assembly over its grain count);
* ``s45_projected_hours``: the full-scale ``sawcut-S45`` built (not timed), stepped for a
  stretch (``s45_measured_steps`` steps right after the build, the isotropic stage's first
  steps, with its ``s45_rebuilds`` contact rebuilds; ``s45_step_seconds`` is its mean,
  ``s45_step_seconds_between_rebuilds`` the median of its chunks without a rebuild) on
  numba's default threads (``s45_threads``; both cores here) at the scene's step (the
  paper's 0.2 ns) and projected to its ``t_end`` (goal <= 24 h); beside it the same
  projection at labquake's default step, 0.8 x the eigenvalue bound
  (``s45_projected_hours_default_step``, the step whose error docs/time_step.md measured),
  and the cost of one rebuild with its step check
  (``s45_rebuild_seconds``); not measured with ``quick``.

* ``time_step_study``, ``output_interval_study``, ``grain_size_study``: the speed-against-
  error rows of the demo's time step, output interval and grain size, recorded from
  benchmarks/bench_time_step.py (35 minutes of simulation; docs/time_step.md, whose tables
  ``tests/test_solver_bench_kernels.py`` checks them against), not measured here.

``contact_updates_per_s_2_threads`` and ``speedup_2_threads``: the same step on two of
numba's threads, timed in turn with one thread, the speed-up the median of the pairs'
ratios (``thread_pairs_seconds``).  On the threads run the contact kernel in chunks and
the scatter and gather in ranges of bodies, all in the serial order, and the integration
passes (kicks, drift, the step's work in fixed blocks of rows, the rebuild test, the
zeroing of the forces) in ranges of rows, so the bits do not depend on the thread count;
pressure, membrane strips and finite elements stay serial.
``None`` on a machine with one CPU.  Every other figure is one thread.
"""

from __future__ import annotations

import time

import numpy as np

GOALS = {
    "ratio_to_bare": 0.25,
    "speedup_2_threads": 1.7,
    "step_per_grain_spread": 0.20,
    "s45_projected_hours": 24.0,
}


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times))


def _assembly(n_grains):
    from ..contact.czm import CZMParams
    from ..grains.tessellation import generate_tessellation
    from ..integration.dynamics import Simulation
    from ..model import build_model

    d = 180e-6
    law = CZMParams(k=2.2e14, p_lim=50e6, p_res=10e6, delta_res=4e-6, delta_loss=8e-6,
                    gamma=0.3)  # fmt: skip
    side = d * np.sqrt(n_grains)
    model = build_model(generate_tessellation(side, side, d, seed=1), 2700.0, plates=False)
    sim = Simulation(model, law, dt=1e-12)
    sim.dt = 0.5 * sim.critical_time_step()
    rng = np.random.default_rng(0)
    model.body_v[: model.n_grains, :2] = rng.normal(0, 1e-3, (model.n_grains, 2))
    sim.run(2)  # compiled, contacts settled
    return model, sim


def _bare_args(sim, jitter=0.0):
    """Arguments of :func:`~labquake.solver.tools._bench_kernels.bare_springs` after its step count:
    as many central springs as ``sim`` has contacts, between each contact's node (sorted) and
    the next node, on a copy of the node positions (moved by normal noise of ``jitter`` m,
    for scenes whose nodes coincide: a zero rest length)."""
    n = sim.contacts.n
    pos = sim.node_pos.copy()
    if jitter:
        pos += np.random.default_rng(0).normal(scale=jitter, size=pos.shape)
    pair_i = np.sort(sim.contacts.node[:n]).astype(np.int64)
    pair_j = (pair_i + 1) % pos.shape[0]
    rest = np.hypot(*(pos[pair_j] - pos[pair_i]).T)
    vel = np.zeros_like(pos)
    inv_m = np.full(pos.shape[0], 1e3)
    return 1e-12, 1.0, pos, vel, inv_m, pair_i, pair_j, rest, np.zeros_like(pos)


def _floor_args(sim):
    """Arguments of :func:`~labquake.solver.tools._bench_kernels.segment_springs` after its step
    count: the simulation's contacts at its current positions, into scratch force arrays."""
    c = sim.contacts
    m = sim.model
    return (float(sim.law[0, 0]), sim.node_pos, sim.vert_pos, m.seg_a, m.seg_b, c.node, c.seg,
            c.shift, c.w, c.n, np.zeros_like(sim.node_f), np.zeros_like(sim.vert_f))  # fmt: skip


def _bare_ceiling(sim, steps, repeats):
    from ._bench_kernels import bare_springs

    args = _bare_args(sim)
    bare_springs(2, *args)
    t = _median_time(lambda: bare_springs(steps, *args), repeats)
    return sim.contacts.n / (t / steps)


def _floor_rate(sim, steps, repeats):
    """Contacts per second of the node-to-segment floor
    (:func:`~labquake.solver.tools._bench_kernels.segment_springs`) on the simulation's contacts."""
    from ._bench_kernels import segment_springs

    args = _floor_args(sim)
    segment_springs(1, *args)
    t = _median_time(lambda: segment_springs(steps, *args), repeats)
    return sim.contacts.n / (t / steps)


def _nbytes(obj):
    """Bytes of the arrays an object holds, directly or in lists and tuples (the broad
    phase's kept output arrays)."""
    total = 0
    for value in vars(obj).values():
        if isinstance(value, np.ndarray):
            total += value.nbytes
        elif isinstance(value, (list, tuple)):
            total += sum(v.nbytes for v in value if isinstance(v, np.ndarray))
    return total


# the assemblies timed by every bench, in grains (the full one adds 1e5); the contact rates
# are the largest one's
QUICK_SIZES = (1000, 10_000)


def run_bench(quick: bool = False, progress=None) -> dict:
    """Measure the figures of the module docstring; returns them as one dict."""
    say = progress or (lambda msg: None)
    steps, repeats = (20, 3) if quick else (50, 5)
    out = {"machine": _machine(), "quick": bool(quick)}
    step_seconds = {}
    import numba

    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    two = None
    try:
        sizes = QUICK_SIZES + (() if quick else (100_000,))
        built = {}
        for n in sizes:
            say(f"assembly of {n} grains")
            built[n] = _assembly(n)
        # the sizes in turn, round after round (a slower spell of the shared machine then
        # hits every size, not one): the median of each size's rounds, over its steps
        rounds = {n: [] for n in sizes}
        for _ in range(repeats):
            for n in sizes:
                sim = built[n][1]
                rounds[n].append(_median_time(lambda sim=sim: sim.run(steps), 1) / steps)
        for n in sizes:
            step_seconds[n] = float(np.median(rounds[n]))
        model, sim = built[QUICK_SIZES[-1]]
        del built  # (the other sizes' memory back)
        t = step_seconds[QUICK_SIZES[-1]]
        out["contact_updates_per_s"] = sim.contacts.n / t
        out["bare_updates_per_s"] = _bare_ceiling(sim, steps, repeats)
        out["ratio_to_bare"] = out["contact_updates_per_s"] / out["bare_updates_per_s"]
        out["floor_updates_per_s"] = _floor_rate(sim, steps, repeats)
        # the contact history twice: a rebuild fills the spare one, reused by the next
        out["bytes_per_grain"] = (
            _nbytes(model) + _nbytes(sim) + 2 * _nbytes(sim.contacts)
        ) / model.n_grains
        out["contacts_per_grain"] = sim.contacts.n / model.n_grains
        if numba.config.NUMBA_NUM_THREADS >= 2:
            numba.set_num_threads(2)
            sim.run(2)  # the parallel kernel compiled
            # one and two threads in turn, the speed-up the median of the pairs' ratios
            # (a slower spell of the shared machine then hits both of a pair)
            pairs = []
            for _ in range(repeats):
                pair = []
                for n_threads in (1, 2):
                    numba.set_num_threads(n_threads)
                    pair.append(_median_time(lambda sim=sim: sim.run(steps), 1) / steps)
                pairs.append(pair)
            numba.set_num_threads(1)
            pairs = np.array(pairs)
            two = float(np.median(pairs[:, 1]))
            out["contact_updates_per_s_2_threads"] = sim.contacts.n / two
            out["speedup_2_threads"] = float(np.median(pairs[:, 0] / pairs[:, 1]))
            out["thread_pairs_seconds"] = pairs.tolist()  # per step: [1 thread, 2]
    finally:
        numba.set_num_threads(threads)
    out.setdefault("contact_updates_per_s_2_threads", None)
    out.setdefault("speedup_2_threads", None)
    out.setdefault("thread_pairs_seconds", None)
    out["step_seconds"] = step_seconds
    per_grain = np.array([t / n for n, t in step_seconds.items()])
    out["step_per_grain_spread"] = float(per_grain.max() / per_grain.min() - 1.0)
    say("finite elements of the demo")
    out["fem_element_updates_per_s"] = _fem_rate(repeats)
    out["s45_projected_hours"] = None
    if not quick:
        say("sawcut-S45 at full scale (building takes a minute)")
        out.update(_s45(steps=20, repeats=8))
    out["goals"] = dict(GOALS)
    out["time_step_study"] = [
        dict(zip(("step_fraction", "seconds_per_simulated_us", "first_peak", "events",
                  "broken_percent"), row, strict=True))
        for row in TIME_STEP_STUDY
    ]  # fmt: skip
    out["output_interval_study"] = [
        dict(zip(("step_fraction", "every", "interval_ns", "events", "largest_mw",
                  "events_found_percent", "moment_found_percent"), row, strict=True))
        for row in OUTPUT_INTERVAL_STUDY
    ]  # fmt: skip
    out["grain_size_study"] = [
        dict(zip(("grain_um", "grains", "time_step_ns", "seconds_per_simulated_us",
                  "first_peak", "events", "broken_percent"), row, strict=True))
        for row in GRAIN_SIZE_STUDY
    ]  # fmt: skip
    return out


def _fem_rate(repeats):
    from ..continuum._kernels import fem_forces
    from ..experiments.sawcut import SawcutRun, SawcutSpec

    run = SawcutRun(SawcutSpec(fault_surface="flat", time_step_bound="gershgorin"))
    m = run.model
    fe = np.zeros((m.n_points, 2))
    fd = np.zeros((m.n_points, 2))
    args = (m.tri, m.tri_dndx, m.tri_area, m.tri_lam, m.tri_mu, m.tri_beta, m.corotational,
            m.point_q, m.point_v, fe, fd)  # fmt: skip
    fem_forces(*args)
    reps = 200
    t = _median_time(lambda: [fem_forces(*args) for _ in range(reps)], repeats) / reps
    return m.tri.shape[0] / t


def _s45(steps, repeats):
    import numba

    from ..experiments.sawcut import SawcutRun
    from ..scenes import load_scene

    scene = load_scene("sawcut-S45")
    t0 = time.perf_counter()
    run = SawcutRun(scene.spec())
    build = time.perf_counter() - t0
    sim = run.sim
    default_dt = sim.dt  # labquake's default: 0.8 x the eigenvalue bound (docs/time_step.md)
    dt = scene.time_step if scene.time_step <= 0.8 * run.step_bound else sim.dt
    sim.dt = dt
    sim.global_damping = run.default_isotropic_damping()
    sim.run(2)
    # chunks of steps: the projection takes the mean over all of them, rebuilds included
    # (they come every 30-60 steps here, the fault tips ringing under the new confinement),
    # and the step between rebuilds is the median of the chunks without one
    r0 = sim.rebuilds
    chunk_times, quiet = [], []
    for _ in range(repeats):
        before = sim.rebuilds
        t0 = time.perf_counter()
        sim.run(steps)
        chunk_times.append((time.perf_counter() - t0) / steps)
        if sim.rebuilds == before:
            quiet.append(chunk_times[-1])
    t = float(np.mean(chunk_times))
    rebuilds = sim.rebuilds - r0

    def rebuild():
        sim._rebuild()
        sim.check_time_step(sim.dt, _points_current=True)  # (as in Simulation.run)

    t_rebuild = _median_time(rebuild, 3)
    return {
        "s45_projected_hours": t * scene.t_end / dt / 3600.0,
        "s45_step_seconds": t,
        "s45_time_step": dt,
        "s45_default_time_step": default_dt,
        "s45_projected_hours_default_step": t * scene.t_end / default_dt / 3600.0,
        "s45_step_seconds_between_rebuilds": float(np.median(quiet)) if quiet else None,
        "s45_measured_steps": steps * repeats,
        "s45_rebuilds": rebuilds,
        "s45_rebuild_seconds": t_rebuild,
        "s45_grains": run.model.n_grains,
        "s45_contacts": sim.contacts.n,
        "s45_build_seconds": build,
        "s45_threads": numba.get_num_threads(),
    }


def _machine():
    import os
    import platform

    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} logical CPUs, {platform.system()}"


# benchmarks/bench_time_step.py, docs/time_step.md: the full demo (145 us) at fractions of the
# eigenvalue step bound, medians of three realisations at 0.4, 0.8 and 1.0 (35 minutes of
# computing, so recorded here rather than measured by `labquake bench`)
TIME_STEP_STUDY = [  # (dt / bound, wall s per simulated us, first peak, events, broken %)
    (0.4, 1.391, 0.4289, 28, 30.6),
    (0.6, 1.120, 0.4275, 21, 29.5),
    (0.8, 0.832, 0.4173, 19, 28.7),
    (0.9, 0.765, 0.4407, 20, 29.4),
    (1.0, 0.670, 0.4186, 25, 29.7),
]


# the same study (docs/time_step.md, "The output interval"): the stations' record of the
# runs at 0.4 and 0.8 x the bound decimated to every k-th sample and catalogued again
OUTPUT_INTERVAL_STUDY = [  # (dt / bound, every, interval ns, events, largest Mw,
    # events found %, moment found %): medians of the three realisations
    (0.4, 1, 155, 28, -4.52, 100, 100),
    (0.4, 2, 310, 16, -4.51, 65, 91),
    (0.4, 4, 620, 8, -4.45, 45, 89),
    (0.4, 8, 1240, 6, -4.49, 32, 83),
    (0.8, 1, 155, 19, -4.47, 100, 100),
    (0.8, 2, 310, 8, -4.51, 53, 90),
    (0.8, 4, 620, 4, -4.63, 29, 89),
    (0.8, 8, 1240, 4, -4.68, 24, 85),
]
# and its grain sizes (docs/time_step.md, "Grain size"), 0.8 x each one's own bound, one run
GRAIN_SIZE_STUDY = [  # (grain um, grains, dt ns, wall s per simulated us, first peak, events,
    # broken %)
    (40, 897, 1.24, 1.602, 0.3451, 24, 23.8),
    (50, 570, 1.55, 0.810, 0.4160, 21, 29.3),
    (70, 297, 2.214, 0.254, 0.1280, 3, 24.2),
]


def format_bench(r: dict) -> str:
    """The figures as a table, each beside its goal."""

    def fmt(v, spec):
        return "not measured" if v is None else format(v, spec)

    g = r["goals"]
    rows = [
        ("contact updates/s (1 thread)", fmt(r["contact_updates_per_s"], ".3g"), ""),
        ("bare spring ceiling updates/s", fmt(r["bare_updates_per_s"], ".3g"), ""),
        ("ratio to the ceiling", fmt(r["ratio_to_bare"], ".3f"), f">= {g['ratio_to_bare']}"),
        ("node-to-segment floor updates/s", fmt(r.get("floor_updates_per_s"), ".3g"), ""),
        ("contact updates/s (2 threads)", fmt(r["contact_updates_per_s_2_threads"], ".3g"), ""),
        ("speedup with 2 threads", fmt(r["speedup_2_threads"], ".2f"),
         f">= {g['speedup_2_threads']}"),
        *((f"step [s] at {n} grains", fmt(t, ".4g"), "") for n, t in r["step_seconds"].items()),
        ("cost per grain: spread", fmt(r["step_per_grain_spread"], ".1%"),
         f"<= {g['step_per_grain_spread']:.0%}"),
        ("FEM element updates/s", fmt(r["fem_element_updates_per_s"], ".3g"), ""),
        ("bytes per grain", fmt(r["bytes_per_grain"], ".0f"), ""),
        ("S45 projected wall time [h]", fmt(r["s45_projected_hours"], ".3g"),
         f"<= {g['s45_projected_hours']:g}"),
        ("  at the default step (0.8 x bound) [h]",
         fmt(r.get("s45_projected_hours_default_step"), ".3g"), ""),
        ("  step [s]; without rebuilds; a rebuild [s]",
         "not measured" if r.get("s45_step_seconds") is None else
         f"{r['s45_step_seconds']:.4g}; {fmt(r['s45_step_seconds_between_rebuilds'], '.4g')}; "
         f"{r['s45_rebuild_seconds']:.3g}", ""),
    ]  # fmt: skip
    width = max(len(a) for a, _, _ in rows)
    lines = [f"labquake bench on {r['machine']}" + (" (quick)" if r["quick"] else ""), ""]
    lines += [f"{a:<{width}}  {b:>32}  {c}" for a, b, c in rows]
    w0 = TIME_STEP_STUDY[0][1]
    g0 = GRAIN_SIZE_STUDY[0][3]
    recorded = [
        ("time step of the demo (recorded, benchmarks/bench_time_step.py; reference 0.4):",
         "  dt/bound   s/us  speed  first peak  events  broken %",
         [f"  {f:8.1f}  {w:5.3f}  {w0 / w:5.2f}  {p:10.4f}  {n:6d}  {b:8.1f}"
          for f, w, p, n, b in TIME_STEP_STUDY]),
        ("output interval (recorded: the same runs' stations decimated; medians of 3):",
         "  dt/bound  every  interval ns  events  largest Mw  events found  moment found",
         [f"  {f:8.1f}  {k:5d}  {ns:11d}  {n:6d}  {mw:10.2f}  {e:11d} %  {m:11d} %"
          for f, k, ns, n, mw, e, m in OUTPUT_INTERVAL_STUDY]),
        ("grain size (recorded: 0.8 x each one's bound, one run each; speed vs finest):",
         "  grain um  grains  dt ns   s/us  speed  first peak  events  broken %",
         [f"  {d:8d}  {n:6d}  {dt:5.3g}  {w:5.3f}  {g0 / w:5.2f}  {p:10.4f}  {e:6d}  {b:8.1f}"
          for d, n, dt, w, p, e, b in GRAIN_SIZE_STUDY]),
    ]  # fmt: skip
    for title, header, table in recorded:
        lines += ["", title, header, *table]
    return "\n".join(lines)


# the device's timed calls hold this many times the CPU's steps (a call's fixed cost,
# measured apart, is then a small share of it)
DEVICE_CALL_STEPS = 5

# the steps a batch of the launch probe queues before it reads the device: few enough that
# their launches (about 25 a step) stay within the driver's queue of pending launches
# (about a thousand), so that issuing them never waits for the device
LAUNCH_PROBE_BATCH = 8


def launch_probe(sim, steps: int) -> dict:
    """Whether the device's step is bound by the host's launches: ``steps`` steps of
    ``sim`` (``device="cuda"``) queued :data:`LAUNCH_PROBE_BATCH` at a time, and the
    host's seconds per step queued issuing their launches (``issue_seconds_per_step``)
    and waiting at each read for the device to finish them (``wait_seconds_per_step``).

    Where the host issues a step more slowly than the device runs it, the device idles
    between kernels and the host waits next to nothing: ``launch_bound`` says so (the
    issuing at least 80 % of the two), and then faster kernels gain nothing, fewer launches
    do.  A device slower than the host makes the host wait about the difference."""
    stepper = sim._device_stepper()
    batch = stepper.batch
    stepper.batch = LAUNCH_PROBE_BATCH
    stepper.issue_seconds = stepper.wait_seconds = 0.0
    queued = stepper.queued
    try:
        sim.run(steps)
    finally:
        stepper.batch = batch
    queued = max(stepper.queued - queued, 1)
    issue = stepper.issue_seconds / queued
    wait = stepper.wait_seconds / queued
    return {"issue_seconds_per_step": issue, "wait_seconds_per_step": wait,
            "launch_bound": bool(issue >= 0.8 * (issue + wait))}  # fmt: skip


DEVICE_GOALS = {
    "s45_projected_hours": 2.0,
    "contact_updates_per_s": 1e9,
    "step_per_grain_spread": 0.20,
    "s45_device_gigabytes": 8.0,
}


def run_bench_device(quick: bool = False, progress=None) -> dict:
    """``labquake bench --device cuda``: the same step on the CUDA device beside the CPU's
    figures of this machine (one thread), with the device's goals.

    * ``device_step_seconds``: seconds per step of a free bonded assembly against grain
      count (1e3, 1e4 and, without ``quick``, 1e5), the sizes timed in turn, round after
      round, without a call's fixed cost (``device_call_seconds``: ``Simulation.run(0)``,
      the state to the device and back, which a run pays once per history interval);
      ``cpu_step_seconds`` the same assemblies on one CPU thread (1e5 skipped there: it
      takes minutes), and their ratio ``speedup``;
    * ``contact_updates_per_s``: the 1e4- (1e5-) grain assembly's contacts per second;
    * ``agreement``: the largest relative difference of the bodies' positions and
      velocities between the device and the CPU after the timed steps, from one state
      (the compiler's fused multiply-adds make it nonzero; goal ≤ 1e-12 per step is the
      test suite's);
    * ``device_bytes_per_grain``: device memory the stepper of the largest assembly holds,
      per grain (from the driver's free memory before and after);
    * ``launch_probe``: the largest assembly's host seconds per step issuing the launches
      and waiting for the device, and whether the step is bound by the launches
      (:func:`launch_probe`; ``s45_launch_probe`` the same on the S45);
    * ``s45_projected_hours``: the full ``sawcut-S45`` stepped for a stretch on the device
      and projected to its ``t_end`` at the scene's step (not with ``quick``), its steps
      (``s45_step_seconds``, rebuilds included) plus a call's fixed cost
      (``s45_call_seconds``) per history interval, with ``s45_device_gigabytes``.

    Refuses (``RuntimeError``) without a CUDA device, and under numba's CUDA simulator,
    whose speed means nothing.
    """
    import os

    from numba import cuda

    if os.environ.get("NUMBA_ENABLE_CUDASIM") == "1" or not cuda.is_available():
        raise RuntimeError(
            "--device cuda needs a CUDA device (numba finds none"
            + (", and NUMBA_ENABLE_CUDASIM=1 selects the simulator)" if
               os.environ.get("NUMBA_ENABLE_CUDASIM") == "1" else ")")
        )  # fmt: skip
    import numba

    say = progress or (lambda msg: None)
    steps, repeats = (20, 3) if quick else (50, 5)
    out = {"machine": _machine(), "quick": bool(quick),
           "device_name": cuda.get_current_device().name.decode()
           if isinstance(cuda.get_current_device().name, bytes)
           else str(cuda.get_current_device().name)}  # fmt: skip
    threads = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        sizes = (1000, 10_000) + (() if quick else (100_000,))
        pairs = {}
        for n in sizes:
            say(f"assembly of {n} grains, CPU and device")
            model_c, sim_c = _assembly(n)
            model_d, sim_d = _assembly(n)
            free0 = cuda.current_context().get_memory_info()[0]
            sim_d.device = "cuda"
            sim_d.run(2)  # compiled, the stepper built
            held = free0 - cuda.current_context().get_memory_info()[0]
            sim_c.run(2)
            pairs[n] = (sim_c, sim_d, held, model_c, model_d)
        dev_rounds = {n: [] for n in sizes}
        call_rounds = {n: [] for n in sizes}
        cpu_rounds = {n: [] for n in sizes}
        for _ in range(repeats):
            for n in sizes:
                sim_c, sim_d = pairs[n][:2]
                # a call's fixed cost (the state up and back) apart from its steps: a
                # run calls the loop once per history interval, thousands of steps
                t0 = _median_time(lambda s=sim_d: s.run(0), 1)
                t1 = _median_time(lambda s=sim_d: s.run(DEVICE_CALL_STEPS * steps), 1)
                call_rounds[n].append(t0)
                dev_rounds[n].append(max(t1 - t0, 0.0) / (DEVICE_CALL_STEPS * steps))
                if n <= 10_000:
                    cpu_rounds[n].append(_median_time(lambda s=sim_c: s.run(steps), 1) / steps)
    finally:
        numba.set_num_threads(threads)
    out["device_step_seconds"] = {n: float(np.median(v)) for n, v in dev_rounds.items()}
    out["device_call_seconds"] = {n: float(np.median(v)) for n, v in call_rounds.items()}
    out["cpu_step_seconds"] = {n: float(np.median(v)) for n, v in cpu_rounds.items() if v}
    out["speedup"] = {n: out["cpu_step_seconds"][n] / out["device_step_seconds"][n]
                      for n in out["cpu_step_seconds"]}  # fmt: skip
    largest = sizes[-1]
    sim_c, sim_d, held, model_c, model_d = pairs[largest]
    out["contact_updates_per_s"] = sim_d.contacts.n / out["device_step_seconds"][largest]
    per_grain = np.array([t / n for n, t in out["device_step_seconds"].items()])
    out["step_per_grain_spread"] = float(per_grain.max() / per_grain.min() - 1.0)
    out["device_bytes_per_grain"] = held / model_d.n_grains
    agreement = {}
    for n in out["cpu_step_seconds"]:
        sim_c, sim_d, _, mc, md = pairs[n]
        same_steps = sim_c.steps == sim_d.steps
        scale = max(float(np.abs(mc.body_q[:, :2]).max()), 1e-300)
        agreement[n] = {
            "steps": [sim_c.steps, sim_d.steps],
            "position_max_rel": float(np.abs(mc.body_q[:, :2] - md.body_q[:, :2]).max() / scale)
            if same_steps else None,
            "velocity_max_rel": float(np.abs(mc.body_v - md.body_v).max()
                                      / max(float(np.abs(mc.body_v).max()), 1e-300))
            if same_steps else None,
        }  # fmt: skip
    out["agreement"] = agreement
    out["launch_probe"] = launch_probe(sim_d, DEVICE_CALL_STEPS * steps)
    out["s45_projected_hours"] = None
    if not quick:
        say("sawcut-S45 at full scale on the device (building takes a minute)")
        out.update(_s45_device(steps=200, repeats=5))
    out["goals"] = dict(DEVICE_GOALS)
    return out


def _s45_device(steps, repeats):
    from numba import cuda

    from ..experiments.sawcut import SawcutRun
    from ..scenes import load_scene

    scene = load_scene("sawcut-S45")
    run = SawcutRun(scene.spec())
    sim = run.sim
    dt = scene.time_step if scene.time_step <= 0.8 * run.step_bound else sim.dt
    sim.dt = dt
    sim.global_damping = run.default_isotropic_damping()
    free0 = cuda.current_context().get_memory_info()[0]
    sim.device = "cuda"
    sim.run(2)
    held = free0 - cuda.current_context().get_memory_info()[0]
    stepper = sim._device_stepper()
    stepper.reads = stepper.queued = stepper.idle = 0
    # the steps apart from a call's fixed cost (the state up and back), which a run pays
    # once per history interval
    call = _median_time(lambda: sim.run(0), repeats)
    t = max(_median_time(lambda: sim.run(steps), repeats) - call, 0.0) / steps
    n_steps = scene.t_end / dt
    # one call of the loop per history interval (the fault driver's chunk)
    every = max(1, round((scene.output_interval or 100 * dt) / dt))
    n_calls = n_steps / max(round((scene.history_interval or 10 * every * dt) / dt), 1)
    reads, queued, idle = stepper.reads, stepper.queued, stepper.idle
    return {
        "s45_projected_hours": (t * n_steps + call * n_calls) / 3600.0,
        "s45_step_seconds": t,
        "s45_call_seconds": call,
        "s45_time_step": dt,
        "s45_grains": run.model.n_grains,
        "s45_contacts": sim.contacts.n,
        "s45_device_gigabytes": held / 1e9,
        # the host's reads of the device per step done, and the steps queued past a halt
        "s45_reads_per_step": reads / max(queued - idle, 1),
        "s45_idle_fraction": idle / max(queued, 1),
        "s45_launch_probe": launch_probe(sim, steps),
    }


def format_bench_device(r: dict) -> str:
    """The device bench as a table, goals beside."""
    g = r["goals"]
    lines = [f"labquake bench --device cuda on {r['device_name']} "
             f"(host: {r['machine']}){' (quick)' if r['quick'] else ''}", ""]  # fmt: skip
    lines.append(f"{'grains':>8}  {'device s/step':>14}  {'CPU s/step':>12}  {'speed-up':>9}"
                 f"  {'device s/call':>13}")  # fmt: skip
    for n, t in r["device_step_seconds"].items():
        c = r["cpu_step_seconds"].get(n)
        sp = r["speedup"].get(n)
        call = r.get("device_call_seconds", {}).get(n)
        lines.append(f"{n:>8}  {t:>14.4g}  {c if c is None else format(c, '.4g'):>12}  "
                     f"{sp if sp is None else format(sp, '.1f'):>9}"
                     f"  {call if call is None else format(call, '.4g'):>13}")  # fmt: skip
    lines += [
        "",
        f"contact updates/s on the device   {r['contact_updates_per_s']:.3g}  "
        f"(goal >= {g['contact_updates_per_s']:.0e})",
        f"cost per grain: spread            {100 * r['step_per_grain_spread']:.1f} %  "
        f"(goal <= {100 * g['step_per_grain_spread']:.0f} %)",
        f"device bytes per grain            {r['device_bytes_per_grain']:.0f}",
    ]
    probes = [("", r.get("launch_probe")), ("S45 ", r.get("s45_launch_probe"))]
    for name, p in probes:
        if p:
            bound = "bound by the launches" if p["launch_bound"] else "the device the bound"
            lines.append(f"{name}host s/step issuing, waiting    "
                         f"{p['issue_seconds_per_step']:.3g}, "
                         f"{p['wait_seconds_per_step']:.3g}  ({bound})")  # fmt: skip
    for n, a in r["agreement"].items():
        lines.append(f"device vs CPU at {n} grains: positions {a['position_max_rel']}, "
                     f"velocities {a['velocity_max_rel']} (max relative)")  # fmt: skip
    if r.get("s45_projected_hours") is not None:
        lines.append(f"S45 projected wall time [h]       {r['s45_projected_hours']:.2f}  "
                     f"(goal <= {g['s45_projected_hours']})")  # fmt: skip
        lines.append(f"S45 device memory [GB]            {r['s45_device_gigabytes']:.2f}  "
                     f"(goal <= {g['s45_device_gigabytes']})")  # fmt: skip
        if "s45_reads_per_step" in r:
            lines.append(f"S45 host reads per step           {r['s45_reads_per_step']:.3f}  "
                         f"({100 * r['s45_idle_fraction']:.1f} % of queued steps past a "
                         "halt)")  # fmt: skip
    return "\n".join(lines)
