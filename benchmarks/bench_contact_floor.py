"""How far a contact step can go on this machine: the bare spring ceiling, the
node-to-segment floor and labquake's contact kernel on the same contacts, and what they
imply for the full-scale ``sawcut-S45`` (the goal: <= 24 h on 2 cores).

    python benchmarks/bench_contact_floor.py [--grains 10000] [--rounds 7] [--s45]

On the free bonded assembly of ``labquake bench`` (1e4 grains, d = 180 µm), one numba thread,
timed in turn, round after round (this machine is shared and noisy: only ratios measured in
one round are compared), ns per contact:

* ``bare``: ``labquake bench``'s ceiling, central springs between sequential point pairs
  (``pair_j = pair_i + 1``), forces and a symplectic Euler update of the points;
* ``floor``: :func:`~labquake.solver.tools._bench_kernels.segment_springs`, a linear spring along
  each contact's segment normal, read and written in labquake's layout (node, segment, its two
  vertices, the moment as a vertex couple), nothing else: the least a node-to-segment contact
  costs here, before any physics;
* ``kernel``: :func:`~labquake.solver.contact._kernels.contact_forces` (the law, damage,
  damping, segment walk, corners, state and bond work; the stored energies off, as in the
  steps between outputs);
* ``step``: a whole step (vertex and node updates, the kernel, scatter and gather, kicks,
  drift, the rebuild test), per contact, as ``contact_updates_per_s`` counts it.

Then the S45 at each of these costs per contact, on two ideal threads (2x), at the scene's
step (the paper's 0.2 ns) and at labquake's default (0.8 x the eigenvalue bound, 0.296 ns),
with the 1e4-grain costs and the S45's 383 617 contacts (docs/performance.md); ``--s45`` builds
the scene (a minute), steps it 40 times and times the same cases on its own contacts, whose
costs and count it then projects.
Speed is measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse

import numpy as np

S45_CONTACTS = 383_617  # docs/performance.md: the S45's list after its first rebuilds
S45_DEFAULT_STEP = 0.296e-9  # 0.8 x its eigenvalue bound (bench: s45_default_time_step)


def measure(sim, rounds, steps=20):
    """ns per contact of the four cases on ``sim``'s contacts, one thread, in turn."""
    import numba

    from labquake.solver.contact._kernels import contact_forces
    from labquake.solver.tools._bench_kernels import bare_springs, segment_springs
    from labquake.solver.tools.bench import _bare_args, _floor_args, _median_time

    numba.set_num_threads(1)
    groups = sim.kernel_groups()
    g, c, b = groups["geometry"], groups["contacts"], groups["buffers"]
    vert_pos, vert_vel, vert_invm = g.vert_pos, g.vert_vel, g.vert_invm
    node_pos, node_vel, node_invm, node_w = g.node_pos, g.node_vel, g.node_invm, g.node_w
    seg_a, seg_b, seg_next, seg_prev, seg_corner = (
        g.seg_a,
        g.seg_b,
        g.seg_next,
        g.seg_prev,
        g.seg_corner,
    )
    ca = (c.node, c.body, c.seg, c.t, c.dn, c.dt, c.pn, c.pt, c.damage, c.dmax, c.slip, c.lost,
          c.law, c.w, c.shift)  # fmt: skip
    n, law, c_damp = c.n, c.laws, c.damp
    node_f, vert_f, acc = b.node_f, b.vert_f, b.acc
    # the floor and the kernel write into copies (forces, contact state, energies) and read
    # the positions, which the whole steps move between rounds (by < 1e-3 of a grain)
    nf, vf, acc = node_f.copy(), vert_f.copy(), acc.copy()
    state = [a.copy() for a in ca]
    # (the ceiling's points moved by 1e-9 of a grain: nodes that coincide, as at the S45's
    # block-layer ties, would give a central spring a zero length)
    bare_args = _bare_args(sim, jitter=1e-13)
    floor_args = _floor_args(sim)

    def bare():
        bare_springs(steps, *bare_args)

    def floor():
        segment_springs(steps, *floor_args)

    def kernel():
        for _ in range(steps):
            contact_forces(node_pos, node_vel, node_invm, node_w, vert_pos, vert_vel,
                           vert_invm, seg_a, seg_b, seg_next, seg_prev, seg_corner, *state, n,
                           law, c_damp, nf, vf, acc, False)  # fmt: skip

    def step():
        sim.run(steps)

    cases = {"bare": bare, "floor": floor, "kernel": kernel, "step": step}
    for fn in cases.values():
        fn()  # compiled
    ns = {name: [] for name in cases}
    for _ in range(rounds):
        for name, fn in cases.items():
            ns[name].append(_median_time(fn, 3) / steps / n * 1e9)
    return n, {name: np.array(v) for name, v in ns.items()}


def s45_sim():
    """The full-scale S45 after its first steps, at the scene's step (as ``labquake bench``)."""
    from labquake.solver.experiments.sawcut import SawcutRun
    from labquake.solver.scenes import load_scene

    scene = load_scene("sawcut-S45")
    run = SawcutRun(scene.spec())
    sim = run.sim
    default_dt = sim.dt
    sim.dt = scene.time_step
    sim.global_damping = run.default_isotropic_damping()
    sim.run(40)
    return sim, default_dt


def _table(ns):
    print(f"{'':8} {'median ns':>10} {'range':>15} {'bare / x':>9}")
    for name, v in ns.items():
        ratio = np.median(ns["bare"] / v)
        print(f"{name:8} {np.median(v):10.1f} {v.min():7.1f}-{v.max():<7.1f} {ratio:9.3f}")
    print(f"floor / bare {np.median(ns['floor'] / ns['bare']):.2f}, kernel / floor "
          f"{np.median(ns['kernel'] / ns['floor']):.2f}, step / kernel "
          f"{np.median(ns['step'] / ns['kernel']):.2f}")  # fmt: skip


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grains", type=int, default=10_000)
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--s45", action="store_true", help="build the S45 for its figures")
    args = ap.parse_args(argv)
    from labquake.solver.scenes import load_scene
    from labquake.solver.tools.bench import _assembly

    _, sim = _assembly(args.grains)
    n, ns = measure(sim, args.rounds)
    print(f"{args.grains} grains, {n} contacts, one thread, {args.rounds} rounds "
          "(ns per contact; ratios within each round, then their median)")  # fmt: skip
    _table(ns)
    scene = load_scene("sawcut-S45")
    contacts, default_dt = S45_CONTACTS, S45_DEFAULT_STEP
    if args.s45:
        del sim
        sim, default_dt = s45_sim()
        n, ns = measure(sim, args.rounds)
        contacts = n
        print(f"\nsawcut-S45 after 40 steps, {n} contacts, one thread (its step on one "
              "thread; its runs use two), the same cases:")  # fmt: skip
        _table(ns)
    print(f"\nsawcut-S45: {contacts} contacts, t_end {scene.t_end:g} s; hours on two ideal "
          "threads (2x one thread) if a whole step cost, per contact, as much as:")  # fmt: skip
    head_scene = f"scene step {scene.time_step:.3g} s"
    head_default = f"default step {default_dt:.3g} s"
    print(f"{'':8} {head_scene:>20} {head_default:>22}")
    for name, v in ns.items():
        per_step = np.median(v) * 1e-9 * contacts / 2.0
        print(f"{name:8} {per_step * scene.t_end / scene.time_step / 3600:20.1f} "
              f"{per_step * scene.t_end / default_dt / 3600:22.1f}")  # fmt: skip
    for label, dt in (("the scene's", scene.time_step), ("the default", default_dt)):
        need = 24 * 3600 * 2.0 / (contacts * scene.t_end / dt) * 1e9
        print(f"24 h at {label} step needs <= {need:.1f} ns per contact per step on one "
              "thread with an ideal 2x (all of the step, not the kernel alone)")  # fmt: skip


if __name__ == "__main__":
    main()
