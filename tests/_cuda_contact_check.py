"""The CUDA contact and finite-element kernels against the CPU kernels (run as a script).

``python tests/_cuda_contact_check.py MODE``: MODE ``simulate`` runs both on models of
bonded grains (with rigid plates: CZM and wall laws) over several steps of motion, under
numba's CUDA simulator (the caller sets ``NUMBA_ENABLE_CUDASIM=1``), and prints one JSON
line of comparisons; MODE ``ptx`` compiles every CUDA kernel for compute capability 9.0
with the argument types of a real call (needs numba-cuda and the CUDA compiler, no device)
and prints the PTX sizes.  The test suite runs it in a subprocess because the simulator
must be chosen before numba's CUDA module is first imported.
"""

from __future__ import annotations

import json
import sys

import numpy as np

from labquake.solver.contact._kernels import contact_forces, scatter_node_forces
from labquake.solver.contact.czm import CZMParams
from labquake.solver.grains.tessellation import generate_tessellation
from labquake.solver.integration.dynamics import Simulation
from labquake.solver.model import build_model


def assembly(nx, ny, plates, seed=5, perturb=True):
    """Bonded grains perturbed so that bonds are loaded, damaged and some broken (not
    perturbed: as tessellated)."""
    d = 100e-6
    model = build_model(generate_tessellation(nx * d, ny * d, d, seed=seed), 2700.0,
                        plates=plates)  # fmt: skip
    czm = CZMParams(3.92e15 * 10e-6 / d, 50e6, 10e6, 0.2e-6 * d / 10e-6, 0.4e-6 * d / 10e-6)
    sim = Simulation(model, czm, 1e-12, lost_drop=None)
    if not perturb:
        return model, sim
    rng = np.random.default_rng(11)
    model.body_q[:, :2] += rng.normal(scale=2 * czm.delta_res, size=(model.n_bodies, 2))
    model.body_v[:, :2] = rng.normal(scale=1.0, size=(model.n_bodies, 2))
    sim._update_points()
    return model, sim


def _call(kernel, sim, arrays, damp, energy, extra=()):
    m = sim.model
    node_f = np.zeros_like(sim.node_f)
    vert_f = np.zeros_like(sim.vert_f)
    acc = np.full_like(sim.acc, 7.0)  # entries the kernel must leave alone keep 7
    stuck = kernel(
        sim.node_pos, sim.node_vel, sim.node_invm, m.node_weight, sim.vert_pos, sim.vert_vel,
        sim.vert_invm, m.seg_a, m.seg_b, m.seg_next, m.seg_prev, sim.seg_corner, *arrays,
        sim.contacts.n, sim.law, damp, node_f, vert_f, acc, energy, *extra,
    )  # fmt: skip
    return stuck, node_f, vert_f, acc


def _cpu(sim, arrays, damp, energy):
    stuck, node_f, vert_f, acc = _call(contact_forces, sim, arrays, damp, energy)
    scatter_node_forces(sim.node_va, sim.node_vb, sim.model.node_xi, node_f, vert_f)
    return stuck, node_f, vert_f, acc


def _max_rel(a, b):
    scale = max(float(np.nanmax(np.abs(a), initial=0.0)), 1e-300)
    return float(np.nanmax(np.abs(a - b), initial=0.0)) / scale


def _failing_once(name):
    """Device scratch whose first request for ``name`` fails as out of memory would."""
    from labquake.solver.contact._cuda_kernels import Scratch

    class FailingOnce(Scratch):
        def get(self, what, *args, **kw):
            if what == self.fail:
                self.fail = None
                raise MemoryError(f"(injected) no device memory for {what}")
            return super().get(what, *args, **kw)

    sc = FailingOnce()
    sc.fail = name
    return sc


def simulate() -> dict:
    from labquake.solver.contact._cuda_kernels import SIMULATOR, contact_forces_device

    out = {"simulator": SIMULATOR, "cases": []}
    for nx, ny, plates, split, energy, steps in (
        (6, 4, False, False, True, 4),
        (5, 4, True, True, False, 3),
    ):
        model, sim = assembly(nx, ny, plates)
        m = sim.model
        c = sim.contacts
        cpu_state = [a.copy() for a in c.kernel_arrays()]
        dev_state = [a.copy() for a in c.kernel_arrays()]
        case = {"contacts": int(c.n), "laws": sorted({int(x) for x in c.law[: c.n]}),
                "steps": []}  # fmt: skip
        rng = np.random.default_rng(3)
        # the device's scratch is kept from step to step; in the first case, the second
        # step's first try fails at an allocation before the segment counts, and the
        # step is tried again on the same scratch
        scratch = _failing_once(None)
        for k in range(steps):
            retried = not plates and k == 1
            damp_cpu = np.zeros((c.law.shape[0], 4)) if split else np.zeros((0, 4))
            damp_dev = damp_cpu.copy()
            seg_before = cpu_state[2][: c.n].copy()
            ref = _cpu(sim, cpu_state, damp_cpu, energy)
            extra = (sim.node_va, sim.node_vb, m.node_xi, None, None, None, scratch)
            if retried:
                scratch.fail = "seg_ptr"
                try:
                    _call(contact_forces_device, sim, dev_state, damp_dev, energy, extra)
                    raise AssertionError("the injected allocation failure did not raise")
                except MemoryError:
                    pass
            got = _call(contact_forces_device, sim, dev_state, damp_dev, energy, extra)
            step = {
                "retried": retried,
                "stuck": [int(ref[0]), int(got[0])],
                "bitwise": {
                    "node_f": bool(np.array_equal(ref[1], got[1])),
                    "vert_f": bool(np.array_equal(ref[2], got[2])),
                    "acc": bool(np.array_equal(ref[3], got[3], equal_nan=True)),
                    "state": bool(
                        all(
                            np.array_equal(a, b, equal_nan=True)
                            for a, b in zip(cpu_state, dev_state, strict=True)
                        )
                    ),
                    "damp": bool(np.array_equal(damp_cpu, damp_dev)),
                },
                "max_rel": {
                    "node_f": _max_rel(ref[1], got[1]),
                    "vert_f": _max_rel(ref[2], got[2]),
                },
                "nonzero_vert_f": int(np.count_nonzero(ref[2])),
                "segments_changed": int(np.count_nonzero(seg_before != cpu_state[2][: c.n])),
                "lost": int(np.count_nonzero(cpu_state[11][: c.n])),
            }
            case["steps"].append(step)
            # move the bodies so that the next step walks, loads and breaks bonds
            model.body_q[:, :2] += rng.normal(scale=0.2e-6, size=(model.n_bodies, 2))
            model.body_q[:, 2] += rng.normal(scale=2e-3, size=model.n_bodies)
            sim._update_points()
        out["cases"].append(case)
    out["fem"] = fem()
    out["forces"] = forces()
    out["steps"] = time_loop()
    out["rebuild"] = rebuild()
    out["step_bound"] = step_bound()
    out["sums"] = sums()
    out["scans"] = scans()
    return out


def scans() -> list:
    """The device's prefix sums (one block, or tiles: totals, their sum, pointers) against
    numpy's, over lengths about the tiles' edges, with and without clearing the counts."""
    from numba import cuda

    from labquake.solver.contact import _cuda_kernels as K

    rng = np.random.default_rng(5)
    out = []
    for n in (0, 1, K.TILE - 1, K.TILE, K.TILE + 1, 12 * K.TILE + 17):
        for clear, one_block in ((False, 0), (True, 0), (True, K.ONE_BLOCK_SCAN)):
            count = rng.integers(0, 7, size=max(n, 1)).astype(np.int64)
            expected = np.concatenate([[0], np.cumsum(count[:n])])
            d_count = cuda.to_device(count)
            ptr = cuda.to_device(np.full(n + 1, -1, np.int64))
            fill = cuda.to_device(np.full(max(n, 1), 9, np.int64))
            K.device_scan(d_count, n, ptr, fill, clear, K.Scratch(), one_block=one_block)
            after = d_count.copy_to_host()
            out.append({
                "n": n, "clear": clear, "tiled": n > one_block,
                "ptr": bool(np.array_equal(ptr.copy_to_host(), expected)),
                "fill": bool(np.all(fill.copy_to_host()[:n] == 0)),
                "count": bool(np.all(after[:n] == 0) if clear
                              else np.array_equal(after, count)),
            })  # fmt: skip
    return out


def sums() -> dict:
    """The two-level sums of a device over several groups of blocks (the test models have
    fewer than SUM_GROUP blocks): the contacts' energies from records, and a step's work
    (the absorbing layers' reference work, the bonds', the work and second kick of bodies
    and points), against the CPU's functions in the CPU's order."""
    from numba import cuda

    from labquake.solver.contact._cuda_kernels import _energy_blocks, _sum_blocks
    from labquake.solver.contact._kernels import (
        ACC_N,
        ACC_STRIP,
        ENERGY_BLOCK,
        SUM_GROUP,
        add_energy,
        group_sums,
    )
    from labquake.solver.integration import _cuda_kernels as S
    from labquake.solver.integration import _dynamics_kernels as D

    rng = np.random.default_rng(3)
    out = {}
    # (1) energies: records of three groups of blocks and a part
    n = 2 * SUM_GROUP * ENERGY_BLOCK + 77
    rec = np.zeros((n, 15))
    rec[:, 12] = rng.normal(size=n) * 10.0 ** rng.integers(-12, 0, size=n)
    rec[:, 13] = rng.normal(size=n) * 10.0 ** rng.integers(-12, 0, size=n)
    rec_i = np.zeros((n, 4), np.int64)
    rec_i[:, 2] = rng.integers(0, 5, size=n)
    rec_i[:, 3] = rng.integers(0, 2, size=n)
    n_blocks = -(-n // ENERGY_BLOCK)
    n_groups = -(-n_blocks // SUM_GROUP)
    blk = np.zeros((n_blocks, ACC_STRIP))
    for b in range(n_blocks):
        t = (0.0,) * ACC_STRIP
        for i in range(b * ENERGY_BLOCK, min(n, (b + 1) * ENERGY_BLOCK)):
            t = add_energy(t, rec_i[i, 2], rec[i, 12], rec[i, 13])
        blk[b] = t
    cpu = np.array([group_sums(blk[:, k], n_blocks, 0.0) for k in range(ACC_STRIP)])
    flat = np.zeros(ACC_STRIP)
    for b in range(n_blocks):  # the blocks in one running sum (no groups)
        flat += blk[b]
    d_blk = cuda.device_array((n_blocks, ACC_STRIP))
    d_hits = cuda.device_array(n_blocks, np.int64)
    d_group = cuda.device_array((n_groups, ACC_STRIP))
    d_group_hits = cuda.device_array(n_groups, np.int64)
    _energy_blocks[n_groups, SUM_GROUP](rec, rec_i, n, d_blk, d_hits, d_group, d_group_hits)
    acc = np.zeros(ACC_N)
    stuck = np.zeros(1, np.int64)
    d_acc, d_stuck = cuda.to_device(acc), cuda.to_device(stuck)
    _sum_blocks[1, ACC_STRIP + 1](np.zeros(3), d_group, d_group_hits, n_groups, True, d_acc,
                                  d_stuck)  # fmt: skip
    dev = d_acc.copy_to_host()[:ACC_STRIP]
    out["energy"] = {
        "groups": n_groups, "bitwise": _same(cpu, dev),
        "hits": int(d_stuck.copy_to_host()[0]) == int(rec_i[:, 3].sum()),
        "flat_differs": not _same(cpu, flat),
    }  # fmt: skip
    # (2) a step's work and second kick: bodies and points of three groups of blocks each
    n_rows = 2 * SUM_GROUP * D.WORK_BLOCK + 130
    shapes = {"body": 3, "point": 2}
    arrays = {}
    for name, dof in shapes.items():
        fcat = rng.normal(size=(n_rows, D.N_CAT, dof)) * 10.0 ** rng.integers(-3, 3, (n_rows, 1, 1))
        fcat_old = fcat + rng.normal(scale=1e-3, size=fcat.shape)
        invm = np.abs(rng.normal(size=(n_rows, dof)))
        invm[rng.random(size=invm.shape) < 0.1] = 0.0  # prescribed directions
        vel = rng.normal(size=(n_rows, dof))
        arrays[name] = (fcat, fcat_old, invm, vel)
    point_vref = rng.normal(size=(n_rows, 2))
    point_vref_src = np.where(rng.random(n_rows) < 0.5, -1, rng.integers(0, n_rows, n_rows))
    dt, half = 1e-9, 0.5e-9
    work0 = rng.normal(size=D.W_N) * 1e-6
    acc = rng.normal(size=ACC_N) * 1e-6
    # the CPU: run_steps' order
    work = work0.copy()
    c_vel = {k: v[3].copy() for k, v in arrays.items()}
    c_ftot = {k: np.zeros_like(v[3]) for k, v in arrays.items()}
    pf, pfo = arrays["point"][:2]
    work[D.W_ABSORB_REF] += D._absorb_reference_work(pf, pfo, point_vref, point_vref_src,
                                                     c_vel["point"], dt)  # fmt: skip
    for law_row in range(D.N_LAWS):
        work[D.W_BOND + law_row] += acc[D.ACC_BOND + law_row]
    for name in shapes:
        fcat, fcat_old, invm, _ = arrays[name]
        D._work_and_kick(fcat, fcat_old, invm, c_vel[name], dt, work, half, c_ftot[name], 0)
    # the device: the stepper's three launches
    d = {k: [cuda.to_device(a) for a in v] for k, v in arrays.items()}
    ftot = {k: cuda.to_device(np.zeros_like(v[3])) for k, v in arrays.items()}
    nb = -(-n_rows // D.WORK_BLOCK)
    ng = -(-nb // SUM_GROUP)
    parts = {k: cuda.device_array((nb, D.W_N)) for k in shapes}
    groups = {k: cuda.device_array((ng, D.W_N)) for k in shapes}
    absorb_part, absorb_group = cuda.device_array(nb), cuda.device_array(ng)
    halt = np.zeros(3)
    S._absorb_blocks[ng, SUM_GROUP](halt, d["point"][0], d["point"][1], point_vref,
                                    point_vref_src, d["point"][3], dt, n_rows, absorb_part,
                                    absorb_group)  # fmt: skip
    S._work_and_kick_blocks[2 * ng, SUM_GROUP](
        halt, *d["body"][:4], parts["body"], groups["body"], ftot["body"], n_rows,
        *d["point"][:4], parts["point"], groups["point"], ftot["point"], n_rows, dt, half,
    )  # fmt: skip
    d_work = cuda.to_device(work0)
    no_group = np.zeros(1, np.int64)
    # (a block narrower than the work terms: each thread takes several)
    S._close_step[1, S.RIGID_THREADS](halt, absorb_group, ng, acc, groups["body"], ng,
                                      groups["point"], ng, d_work, no_group, no_group,
                                      no_group, d["point"][3], np.zeros(n_rows))  # fmt: skip
    out["work"] = {
        "groups": ng, "bitwise": _same(work, d_work.copy_to_host()),
        "velocities": all(_same(c_vel[k], d[k][3].copy_to_host()) for k in shapes),
        "total_forces": all(_same(c_ftot[k], ftot[k].copy_to_host()) for k in shapes),
    }  # fmt: skip
    # (3) rigid groups longer than a thread block (a plate's face), by both launches
    sizes = [3 * S.THREADS + 5, 3, 2 * S.THREADS, 1, 2 * S.RIGID_THREADS + 1]
    group_ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
    n_pts = int(group_ptr[-1]) + 10
    group_points = rng.permutation(n_pts)[: group_ptr[-1]].astype(np.int64)
    group_free = np.array([[1, 1], [1, 0], [0, 1], [1, 1], [1, 1]], np.int64).astype(bool)
    point_v = rng.normal(size=(n_pts, 2)) * 10.0 ** rng.integers(-3, 3, (n_pts, 1))
    point_invm = 10.0 ** rng.uniform(-2, 2, n_pts)
    cpu_v = point_v.copy()
    D.rigid_groups(group_ptr, group_points, group_free, cpu_v, point_invm)
    rev_v = point_v.copy()  # the same sums in the reverse order: other bits
    for g in range(len(sizes)):
        for k in range(2):
            if group_free[g, k]:
                pts = group_points[group_ptr[g]:group_ptr[g + 1]][::-1]
                m = 1.0 / point_invm[pts]
                mass = momentum = 0.0
                for j in range(pts.size):
                    mass += m[j]
                    momentum += m[j] * point_v[pts[j], k]
                rev_v[group_points[group_ptr[g]:group_ptr[g + 1]], k] = momentum / mass
    rows = 2 * len(sizes)
    launches = {}
    for name in ("_rigid_groups", "_close_step"):
        d_v = cuda.to_device(point_v)
        if name == "_rigid_groups":  # (the loop's block, and the widest)
            for width in (S.RIGID_THREADS, S.THREADS):
                d_v = cuda.to_device(point_v)
                S._rigid_groups[rows, width](halt, group_ptr, group_points, group_free, d_v,
                                             point_invm)  # fmt: skip
                launches[f"{name}[{width}]"] = _same(cpu_v, d_v.copy_to_host())
            continue
        else:
            S._close_step[1 + rows, S.RIGID_THREADS](
                halt, absorb_group, 0, acc, groups["body"], 0, groups["point"], 0,
                cuda.to_device(work0), group_ptr, group_points, group_free, d_v, point_invm,
            )  # fmt: skip
        launches[name] = _same(cpu_v, d_v.copy_to_host())
    out["rigid"] = {"sizes": sizes, "threads": S.THREADS, "bitwise": launches,
                    "reverse_differs": not _same(cpu_v, rev_v)}  # fmt: skip
    # (4) the servo over servo lists longer than a block, in its proportional range (the
    # cap unreached: the velocity is the forces' sum) and capped, two block widths
    servo = {}
    n_cat = D.N_CAT
    for n_servo in (1, S.RIGID_THREADS, 2 * S.RIGID_THREADS + 1, 3 * S.THREADS + 5):
        n_pts = n_servo + 7
        pts = rng.permutation(n_pts)[:n_servo].astype(np.int64)
        fcat = rng.normal(size=(n_pts, n_cat, 2)) * 10.0 ** rng.integers(-2, 3, (n_pts, 1, 1))
        v0 = rng.normal(size=(n_pts, 2))
        invm = 10.0 ** rng.uniform(-2, 2, n_pts)
        total = sum(fcat[pts, k, 1].sum() for k in (D.CAT_FEM, D.CAT_VISCOUS, D.CAT_ABSORB,
                                                        D.CAT_CONTACT))  # fmt: skip
        for capped in (False, True):
            params = np.zeros(4)
            params[D.SERVO_TARGET] = total + 3.0
            params[D.SERVO_STIFFNESS_TIME] = 7.0
            params[D.SERVO_CAP] = 0.1 if capped else 10.0  # (|v| about 0.43 uncapped)
            cpu_v, cpu_w = v0.copy(), rng.normal(size=D.W_N)
            dev_w0 = cpu_w.copy()
            D.servo_update(fcat, cpu_v, invm, pts, params, cpu_w)
            for width in (S.RIGID_THREADS, S.THREADS):
                d_v, d_w = cuda.to_device(v0), cuda.to_device(dev_w0)
                S._servo[1, width](halt, fcat, d_v, invm, pts, params, d_w)
                servo[f"{n_servo}/{'capped' if capped else 'proportional'}/{width}"] = (
                    _same(cpu_v, d_v.copy_to_host()) and _same(cpu_w, d_w.copy_to_host()))
            if not capped:  # the forces' order matters: the first block's alone differ
                first = pts[: S.RIGID_THREADS]
                f = 0.0
                for p in first:
                    f += fcat[p, D.CAT_FEM, 1] + fcat[p, D.CAT_VISCOUS, 1]
                    f += fcat[p, D.CAT_ABSORB, 1] + fcat[p, D.CAT_CONTACT, 1]
                v_first = -(params[D.SERVO_TARGET] - f) / params[D.SERVO_STIFFNESS_TIME]
                servo[f"{n_servo}/uncapped_velocity"] = bool(
                    abs(cpu_v[pts[0], 1]) < params[D.SERVO_CAP]
                    and (n_servo <= S.RIGID_THREADS or v_first != cpu_v[pts[0], 1]))
    out["servo"] = servo
    return out


def step_bound() -> list:
    """The device's Gershgorin step bound against the CPU's ``critical_time_step``: bonded
    grains between rigid plates (bodies, CZM and wall contacts, damped), a grain layer
    between two co-rotational continua with absorbing layers (points, elements, ties), and a
    membrane-confined triaxial sample (strips)."""

    from labquake.solver import load_scene
    from labquake.solver.contact._cuda_rebuild import DeviceHistory
    from labquake.solver.experiments.triaxial import TriaxialRun
    from labquake.solver.integration._cuda_kernels import DeviceForces
    from labquake.solver.integration._cuda_time_step import DeviceStepBound

    def case(name, sim):
        m = sim.model
        sim._update_points()
        cpu = sim.critical_time_step(_points_current=True)
        f = DeviceForces(sim)
        state, _, _, _ = f.upload_state()
        f.update_points(state)
        dev = DeviceStepBound(f).gershgorin(state, DeviceHistory.from_host(sim.contacts),
                                            f.fixed["law"])  # fmt: skip
        c = sim.contacts
        return {"case": name, "cpu": cpu, "device": dev, "bitwise": cpu == dev,
                "contacts": int(c.n), "lost": int(c.lost[: c.n].sum()),
                "springs": int(m.spring_a.size), "elements": int(m.tri.shape[0]),
                "bodies": int(m.n_bodies), "points": int(m.n_points)}  # fmt: skip

    out = []
    _, sim = assembly(5, 4, True)
    out.append(case("plates", sim))
    run = _small_shear()
    sim, m = run.sim, run.model
    m.corotational = True
    m.point_q[:, :] += np.random.default_rng(4).normal(scale=0.3e-6, size=m.point_q.shape)
    out.append(case("continua", sim))
    d = 720e-6
    scene = load_scene("triaxial-small", width=6 * d, height=12 * d, isotropic_duration=40e-6,
                       history_interval=1e-6, confinement="membrane", sigma3=40e6)  # fmt: skip
    out.append(case("membrane", TriaxialRun(scene).sim))
    return out


def rebuild() -> list:
    """The device's contact rebuild against the CPU's ``rebuild_contacts``: the first,
    bonded list of plates and grains (not periodic) from an empty history, then from the
    list of a perturbed periodic shear assembly at its margin (fresh pairs), with lost
    contacts left out (``drop_gap``), and at a margin so small that most live contacts are
    kept unseen (retention and the merge); the node ranges and the bond damage per node
    of each list besides."""
    from numba import cuda

    from labquake.solver.contact._cuda_kernels import node_ranges
    from labquake.solver.contact._cuda_rebuild import DeviceHistory, DeviceRebuild
    from labquake.solver.contact.history import ContactHistory, rebuild_contacts

    up = cuda.to_device
    out = []

    def compare(name, sim, old, margin, **kw):
        m = sim.model
        cpu, rep = rebuild_contacts(old, m, sim.node_pos, sim.vert_pos, margin,
                                    sim.czm.delta_lim, convex=sim._convex, **kw)  # fmt: skip
        dev_rb = DeviceRebuild(m, sim._convex)
        bond_tol = 1e-9 * m.grain_size if kw.get("initial") else -1.0
        new, drep = dev_rb.rebuild(
            DeviceHistory.from_host(old), up(sim.node_pos), up(sim.vert_pos), margin,
            sim.czm.delta_lim, bond_tol=bond_tol, drop_gap=kw.get("drop_gap"),
        )  # fmt: skip
        got = new.to_host()
        ptr = dev_rb.node_ranges(new).copy_to_host()
        damage = np.full(m.node_body.size, 0.25)
        damage_dev = up(damage)
        dev_rb.bond_damage(new, up(ptr), damage_dev)
        bonded = cpu.bonded[: cpu.n] == 1
        np.maximum.at(damage, cpu.node[: cpu.n][bonded], cpu.damage[: cpu.n][bonded])
        dropped = dev_rb.dropped_host()
        out.append({
            "case": name, "n": [int(cpu.n), int(got.n)],
            "fields": {k: _same(a[: cpu.n], b[: got.n])
                       for k, a, b in zip(("node", "body", "seg", "t", "dn", "dt", "pn",
                                           "pt", "damage", "dmax", "slip", "lost", "law",
                                           "w", "shift", "bonded"),
                                          _history(cpu), _history(got), strict=True)},
            "report": [[rep.found, rep.new, rep.retained, rep.dropped_lost],
                       [drep["found"], drep["new"], drep["retained"], drep["dropped_lost"]]],
            "dropped_live": drep["dropped_live"],
            "dropped_same": len(dropped) == len(rep.dropped) and all(
                _same(a, b) for a, b in zip(dropped, rep.dropped, strict=True)),
            "node_ranges": _same(ptr, node_ranges(cpu.node, cpu.n, m.node_body.size)),
            "bond_damage": _same(damage, damage_dev.copy_to_host()),
            "bonded": int(cpu.bonded[: cpu.n].sum()),
        })  # fmt: skip
        return cpu

    _, sim = assembly(5, 4, True, perturb=False)
    compare("initial", sim, ContactHistory.empty(1), sim.margin, initial=True)
    run = _small_shear()
    sim, m = run.sim, run.model
    m.body_q[:, :2] += np.random.default_rng(1).normal(scale=1e-6, size=(m.n_bodies, 2))
    sim._update_points()
    old = sim.contacts
    compare("fresh", sim, old, sim.margin)
    compare("drop", sim, old, sim.margin, drop_gap=0.2 * sim.margin)
    compare("retain", sim, old, 0.3e-6)
    return out


def fem() -> list:
    """The finite elements on the device against the CPU kernel: a graded mesh of a
    trapezoid, small-strain and co-rotational (large rotation), Rayleigh damping on half
    the elements, forces accumulated onto non-zero arrays."""
    from labquake.solver.continuum import _kernels as FK
    from labquake.solver.continuum._cuda_kernels import fem_forces_device
    from labquake.solver.continuum.fem import ElasticMaterial, add_continuum
    from labquake.solver.continuum.mesh import graded_mesh
    from labquake.solver.model import empty_model

    trapezoid = np.array([[0.0, 0.0], [2e-3, 0.0], [1.6e-3, 1e-3], [0.3e-3, 1e-3]])
    mesh = graded_mesh(trapezoid, 100e-6, frontier=2, growth=1.4, seed=1, jitter=0.25)
    out = []
    for corot in (False, True):
        model, _ = add_continuum(empty_model(1e-4), mesh, ElasticMaterial(70e9, 0.29, 2700.0),
                                 rayleigh_beta=2e-9, corotational=corot)  # fmt: skip
        beta = model.tri_beta.copy()
        beta[::2] = 0.0
        rng = np.random.default_rng(0)
        th = 0.7 if corot else 0.0
        rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
        q = model.point_q @ rot.T * 1.01 + 5e-8 * rng.standard_normal(model.point_q.shape)
        v = rng.standard_normal(q.shape)
        f0 = rng.standard_normal(q.shape)
        args = (model.tri, model.tri_dndx, model.tri_area, model.tri_lam, model.tri_mu, beta,
                model.corotational)  # fmt: skip
        fe1, fd1, fe2, fd2 = f0.copy(), -f0, f0.copy(), -f0
        e1 = FK.fem_forces(*args, q, v, fe1, fd1)
        e2 = fem_forces_device(*args, q, v, fe2, fd2)
        out.append({
            "corot": corot, "elements": int(model.tri.shape[0]),
            "bitwise": {"force_el": bool(np.array_equal(fe1, fe2)),
                        "force_damp": bool(np.array_equal(fd1, fd2))},
            "energy_rel": abs(e1 - e2) / abs(e1), "energy": e1,
        })  # fmt: skip
    return out


def _small_shear(device="cpu", **spec):
    """A periodic shear assembly of 31 grains between two small continua (CZM and tie
    contacts, absorbing layers, a rigid plate on a servo)."""
    from labquake.solver.experiments.shear import ShearRun, ShearSpec

    spec = ShearSpec(length=0.4e-3, layer_thickness=100e-6, grain_size=50e-6,
                     sample_thickness=0.15e-3, block_height=0.15e-3, mesh_h_max=75e-6,
                     device=device, **spec)  # fmt: skip
    return ShearRun(spec, time_step=None)


def _loaded(run, global_damping=1e4):
    """Follower pressure on two grains' skins, global and Rayleigh damping besides."""
    sim, m = run.sim, run.model
    m.tri_beta[:] = 2e-9
    sim.global_damping = global_damping
    sim.set_pressure(np.flatnonzero((m.seg_body == 0) | (m.seg_body == 1)), 40e6)
    return sim, m


def forces() -> list:
    """The whole force pass (:class:`DeviceForces`) against the CPU's ``compute_forces``
    on the small shear assembly (CZM and tie contacts, finite elements with Rayleigh
    damping, absorbing layers) with follower pressure on two grains' skins and global
    damping, from a perturbed state."""
    from labquake.solver.integration._cuda_kernels import DeviceForces

    sim, m = _loaded(_small_shear())
    rng = np.random.default_rng(7)
    out = []
    for step in range(1):
        m.body_q[:, :2] += rng.normal(scale=0.1e-6, size=(m.n_bodies, 2))
        m.body_v[:] = rng.normal(scale=0.5, size=m.body_v.shape)
        m.point_q += rng.normal(scale=0.05e-6, size=m.point_q.shape)
        m.point_v[:] = rng.normal(scale=0.5, size=m.point_v.shape)
        sim._update_points()
        c = sim.contacts
        saved = [a.copy() for a in c.kernel_arrays()]
        acc0 = sim.acc.copy()
        sim._forces()
        cpu = (sim.body_fcat.copy(), sim.point_fcat.copy(), sim.acc.copy(),
               [a.copy() for a in c.kernel_arrays()])  # fmt: skip
        for a, b in zip(c.kernel_arrays(), saved, strict=True):
            a[...] = b
        sim.acc[...] = acc0
        dev = DeviceForces(sim)
        dev.compute()
        state = [a.copy() for a in c.kernel_arrays()]
        per_cat = [bool(np.array_equal(cpu[0][:, k], dev.body_fcat[:, k]) and
                        np.array_equal(cpu[1][:, k], dev.point_fcat[:, k]))
                   for k in range(cpu[0].shape[1])]  # fmt: skip
        acc_rel = np.abs(cpu[2] - dev.acc) / np.maximum(np.abs(cpu[2]), 1e-300)
        out.append({
            "step": step, "contacts": int(c.n),
            "laws": sorted({int(x) for x in c.law[: c.n]}),
            "elements": int(m.tri.shape[0]), "pressure_segments": int(sim.press_seg.size),
            "categories_bitwise": per_cat,
            "nonzero_categories": [bool(np.any(cpu[0][:, k]) or np.any(cpu[1][:, k]))
                                   for k in range(cpu[0].shape[1])],
            "acc_bond_bitwise": bool(np.array_equal(cpu[2][:10], dev.acc[:10], equal_nan=True)),
            "acc_max_rel": float(np.nanmax(acc_rel)),
            "state_bitwise": bool(all(np.array_equal(a, b, equal_nan=True)
                                      for a, b in zip(cpu[3], state, strict=True))),
        })  # fmt: skip
    return out


def _history(h):
    """Every field of a contact history (the force kernels' arrays and the bond flags)."""
    return (*h.kernel_arrays(), h.bonded)


def _same(x, y) -> bool:
    return bool(np.array_equal(x, y, equal_nan=True))


def time_loop() -> dict:
    """The device time loop (``Simulation.device = "cuda"``) against the CPU's, from the
    same state, on the small shear assembly: (1) with pressure and global damping, its
    grains fast and its margin small enough that every step rebuilds the contact list;
    (2) with its servo, rigid plate group, absorbing layers and fault stations sampled
    every step, through a full station buffer; the elements' Rayleigh damping changed after
    the first call."""
    from labquake.solver.output.stations import StationSampler, build_stations

    def rebuilds(device):
        from labquake.solver.experiments.shear import ShearSpec

        run = _small_shear(device, contact_margin=1.02 * ShearSpec().czm.delta_loss)
        sim, m = _loaded(run)
        m.body_v[:, :2] += np.random.default_rng(2).normal(scale=30.0, size=(m.n_bodies, 2))
        return sim, []

    def shear(device, rebuild_each=False):
        from labquake.solver.experiments.shear import ShearSpec

        margin = {"contact_margin": 1.02 * ShearSpec().czm.delta_loss} if rebuild_each else {}
        run = _small_shear(device, **margin)
        sim, m = run.sim, run.model
        stations = build_stations(m, run.lower, run.upper, run.geometry["origin"], 0.0,
                                  run.spec.grain_size)  # fmt: skip
        kept = []

        def flush():
            kept.append([a.copy() for a in sampler.kernel_arrays()[14:21]])
            sampler.count[0] = 0

        # (a buffer of 8 samples, 4 through a rebuild at every step: one flush either way)
        capacity = 4 if rebuild_each else 8
        sampler = StationSampler(stations, 1, float(m.period), capacity, on_full=flush)
        sim.sampler = sampler
        # every station's walk on the upper chain from its first point: the samples move
        # the walks' starts, which come back to the host with the state
        stations.upper_j[:] = 0
        sim.servo_params[0] = 1.0  # the servo every step
        rng = np.random.default_rng(1)
        # (rebuild_each: grains fast enough to move past the small margin every step)
        m.body_v[:, :2] += rng.normal(scale=30.0 if rebuild_each else 0.5, size=(m.n_bodies, 2))
        m.point_v[m.point_invm > 0] += 0.05
        return sim, kept

    def shear_rebuilds(device):  # the shear case through a rebuild at every step
        return shear(device, rebuild_each=True)

    out = {}
    energies = {}
    for name, build, calls, batch in (
        ("rebuilds", rebuilds, (3, 2), None),
        # four steps queued per read of the device: steps queued past the halts
        ("batched", rebuilds, (3, 2), 4),
        ("shear", shear, (3, 3, 3), None),
        # the same past halts, with the servo, stations and energies of every step
        ("batched_shear", shear_rebuilds, (3, 2), 4),
    ):
        (a, kept_a), (b, kept_b) = build("cpu"), build("cuda")
        assert b.device == "cuda"
        stepper = b._device_stepper()
        stepper.batch = batch
        energies[name] = []
        for k, n in enumerate(calls):
            ea = a.run(n, record_energy=True)
            eb = b.run(n, record_energy=True)
            energies[name].append(_same(ea, eb))
            if k == 0:  # a parameter changed between two calls: the device sees it too
                a.model.tri_beta[:] = b.model.tri_beta[:] = 3e-9
        ma, mb = a.model, b.model
        out[name] = {
            "steps": [a.steps, b.steps], "rebuilds": [a.rebuilds, b.rebuilds],
            "contacts": int(a.contacts.n), "servo_points": int(a.servo_points.size),
            "samples_flushed": [len(kept_a), len(kept_b)],
            "walks_moved": 0 if a.sampler is None
            else int(np.count_nonzero(a.sampler.stations.upper_j)),
            "launches": {"hits": stepper.forces.scratch.launch.hits,
                         "misses": stepper.forces.scratch.launch.misses,
                         "prepared": stepper.forces.scratch.launch.prepared},
            "device_reads": {"reads": stepper.reads, "queued": stepper.queued,
                             "idle": stepper.idle, "issue_seconds": stepper.issue_seconds,
                             "wait_seconds": stepper.wait_seconds},
            "bitwise": {
                "body": _same(ma.body_q, mb.body_q) and _same(ma.body_v, mb.body_v),
                "points": _same(ma.point_q, mb.point_q) and _same(ma.point_v, mb.point_v),
                "forces": _same(a.body_fcat, b.body_fcat) and _same(a.point_fcat, b.point_fcat),
                "work": _same(a.work, b.work),
                "contacts": a.contacts.n == b.contacts.n and all(
                    _same(x[: a.contacts.n], y[: b.contacts.n])
                    for x, y in zip(_history(a.contacts), _history(b.contacts), strict=True)
                ),
                "bond_damage": _same(a.node_damage, b.node_damage),
                "counters": [a.dropped_lost, a.retained_live, a.dropped_live, a.stuck_walks]
                == [b.dropped_lost, b.retained_live, b.dropped_live, b.stuck_walks],
                "stations": all(_same(x, y) for ka, kb in zip(kept_a, kept_b, strict=True)
                                for x, y in zip(ka, kb, strict=True))
                and (a.sampler is None or _same(a.sampler.stations.upper_j,
                                                b.sampler.stations.upper_j)),
                "energies": all(energies[name]),
            },
        }  # fmt: skip
    out["launch_probe"] = _launch_probe()
    out["raises"] = _time_loop_raising()
    out["grains"] = _time_loop_grains()
    out["nan"] = _time_loop_nan()
    out["thrown"] = _time_loop_thrown()
    return out


def _time_loop_thrown() -> dict:
    """A grain thrown 10 km out after a step (the grid is one period wide: 2.5e9 cells):
    both targets' rebuilds refuse the search grid it would need, naming it, before
    allocating it."""
    errors = []
    for device in ("cpu", "cuda"):
        sim = _small_shear(device).sim
        sim.run(1)
        sim.model.body_q[3, :2] += 1e4
        try:
            sim.run(3)
            errors.append(None)
        except (RuntimeError, ValueError) as exc:
            errors.append(f"{type(exc).__name__}: {exc}")
    return {"errors": errors}


def _time_loop_nan() -> dict:
    """A grain's position made NaN after two steps: both targets stop at the step that
    meets it, with the same error, the host holding the state it stopped at."""
    from labquake.solver.integration.dynamics import NonFiniteState

    errors, steps = [], []
    for device in ("cpu", "cuda"):
        sim = _small_shear(device).sim
        sim.run(2)
        sim.model.body_q[3, 0] = np.nan  # (a call uploads the host's state: both targets)
        try:
            sim.run(20)
            errors.append(None)
        except NonFiniteState as exc:
            errors.append(str(exc))
        steps.append(sim.steps)
    return {"errors": errors, "steps": steps}


def _launch_probe() -> dict:
    """The device bench's launch probe (two steps of the small shear assembly): its
    figures, and the stepper's batch and counts after it."""
    from labquake.solver.tools.bench import launch_probe

    sim = _small_shear("cuda").sim
    sim.run(1)
    stepper = sim._device_stepper()
    queued = stepper.queued
    probe = launch_probe(sim, 2)
    return {**probe, "batch_after": stepper.batch, "queued": stepper.queued - queued,
            "steps": sim.steps}  # fmt: skip


def _time_loop_grains() -> dict:
    """Bonded grains between rigid plates, no deformable point at all (the displacement
    maxima have no points' part), thrown so that they rebuild: the CPU's run."""
    sims = []
    for device in ("cpu", "cuda"):
        _, sim = assembly(4, 3, True)
        sim.margin = 1.02 * sim.czm.delta_loss  # (a rebuild distance of 40 nm)
        sim.dt = 0.5 * sim.critical_time_step()
        sim.model.body_v[:, :2] *= 100.0
        if device == "cuda":
            sim.device = "cuda"
        sim.run(6)
        sims.append(sim)
    a, b = sims
    return {
        "steps": [a.steps, b.steps], "rebuilds": [a.rebuilds, b.rebuilds],
        "points": int(a.model.n_points),
        "bitwise": {
            "body": _same(a.model.body_q, b.model.body_q) and _same(a.model.body_v,
                                                                     b.model.body_v),
            "contacts": a.contacts.n == b.contacts.n and all(
                _same(x[: a.contacts.n], y[: b.contacts.n])
                for x, y in zip(_history(a.contacts), _history(b.contacts), strict=True)
            ),
            "work": _same(a.work, b.work),
        },
    }  # fmt: skip


def _time_loop_raising() -> dict:
    """The rebuilding case with its step raised past the critical one: the first rebuild's
    check refuses it on both targets, and the host then holds the state it refused at."""
    from labquake.solver.experiments.shear import ShearSpec
    from labquake.solver.integration.dynamics import TimeStepError

    sims, errors = [], []
    for device in ("cpu", "cuda"):
        run = _small_shear(device, contact_margin=1.02 * ShearSpec().czm.delta_loss)
        sim, m = _loaded(run)
        m.body_v[:, :2] += np.random.default_rng(2).normal(scale=30.0, size=(m.n_bodies, 2))
        sim.dt = 1.2 * sim.step_ratio * sim.critical_time_step()  # (past either bound)
        try:
            sim.run(3)
            errors.append(None)
        except TimeStepError as exc:
            errors.append(str(exc).split(";")[0])
        sims.append(sim)
    a, b = sims
    return {
        "errors": errors, "steps": [a.steps, b.steps], "rebuilds": [a.rebuilds, b.rebuilds],
        "bitwise": {
            "body": _same(a.model.body_q, b.model.body_q) and _same(a.model.body_v,
                                                                     b.model.body_v),
            "points": _same(a.model.point_q, b.model.point_q),
            "contacts": a.contacts.n == b.contacts.n and _same(a.contacts.seg[: a.contacts.n],
                                                               b.contacts.seg[: b.contacts.n]),
            "work": _same(a.work, b.work),
        },
    }  # fmt: skip


def time_loop_arguments() -> dict:
    """Arguments of a real call of each integration kernel, from a small shear run."""
    from labquake.solver.experiments.shear import ShearRun, ShearSpec
    from labquake.solver.output.stations import StationSampler, build_stations

    spec = ShearSpec(length=0.4e-3, layer_thickness=100e-6, grain_size=50e-6,
                     sample_thickness=0.15e-3, block_height=0.15e-3, mesh_h_max=75e-6)  # fmt: skip
    run = ShearRun(spec, time_step=None)
    sim, m = run.sim, run.model
    st = build_stations(m, run.lower, run.upper, run.geometry["origin"], 0.0, spec.grain_size)
    smp = StationSampler(st, 1, float(m.period), 8, on_full=lambda: None).kernel_arrays()
    f2, f1 = m.point_q, np.zeros(1)
    i1 = np.zeros(1, np.int64)
    h = np.zeros(3)  # the halt array
    rec2 = np.zeros((2, 2))
    fcat_b, fcat_p = sim.body_fcat, sim.point_fcat
    w = sim.work
    return {
        "_update_vertices": [m.body_q, m.body_v, m.body_invm, m.vert_body, m.vert_local,
                             m.vert_point, m.point_q, m.point_v, m.point_invm, 1, sim.vert_pos,
                             sim.vert_vel, sim.vert_invm],
        "_update_nodes": [sim.node_va, sim.node_vb, m.node_xi, sim.vert_pos, sim.vert_vel,
                          sim.vert_invm, 1, sim.node_pos, sim.node_vel, sim.node_invm],
        "_start_forces": [h, fcat_b, fcat_p, 1, 1, True, m.point_alpha, m.point_dashpot,
                          m.point_vref, m.point_vref_src, 1.0, m.body_v, m.body_invm, m.point_v,
                          m.point_invm],
        "_pressure_records": [i1, f1, m.seg_a, m.seg_b, m.seg_next, m.seg_prev, m.vert_point,
                              sim.vert_pos, 1, rec2],
        "_strip_records": [i1, i1, f1, f1, sim.vert_pos, 1, rec2, f1],
        "_gather_owners": [h, i1, i1, i1, rec2, 0, 1, 2, 3, 1, 1, m.body_q, sim.vert_pos,
                           fcat_b, fcat_p],
        "_sum_in_blocks": [f1, 1, f1],
        "_store_sum": [h, f1, 1, sim.acc, 0],
        "_first_kick": [h, fcat_b, m.body_invm, m.body_v, 0.5, 1],
        "_kick_total": [h, m.body_v, m.body_invm, m.body_v, 0.5, 1, m.point_v, m.point_v,
                        m.point_v, 1],
        "_drift": [h, m.body_q, m.body_v, 1e-9, 1, m.point_q, m.point_v, 1],
        "_rigid_groups": [h, sim.group_ptr, sim.group_points, sim.group_free, m.point_v,
                          m.point_invm],
        "_absorb_blocks": [h, fcat_p, fcat_p, m.point_vref, m.point_vref_src, m.point_v, 1e-9,
                           1, f1, f1],
        "_work_and_kick_blocks": [h, fcat_b, fcat_b, m.body_invm, m.body_v,
                                  np.zeros((1, w.size)), np.zeros((1, w.size)),
                                  m.body_v.copy(), 1, fcat_p, fcat_p, m.point_v.copy(),
                                  m.point_v, np.zeros((1, w.size)), np.zeros((1, w.size)),
                                  m.point_v.copy(), 1, 1e-9, 0.5],
        "_close_step": [h, f1, 1, sim.acc, np.zeros((1, w.size)), 1, np.zeros((1, w.size)), 1,
                        w, sim.group_ptr, sim.group_points, sim.group_free, m.point_v,
                        m.point_invm],
        "_energy_row": [h, m.body_v, m.body_invm, m.point_v, m.point_invm, sim.acc,
                        np.zeros(4)],
        "_servo": [h, fcat_p, m.point_v, m.point_invm, sim.servo_points, sim.servo_params, w],
        "_sample_frame": [m.point_q, smp[2], smp[6], smp[7], np.zeros(6)],
        "_sample_each": [h, m.point_q, m.point_v, *smp[1:6], *smp[7:12], m.tri, m.tri_dndx,
                         m.tri_lam, m.tri_mu, bool(m.corotational), smp[14][0], smp[15][0],
                         smp[16][0], smp[17][0], smp[13], np.zeros(6), 1, np.zeros((1, 2))],
        "_sample_close": [h, smp[12], np.zeros((1, 2)), 1, np.zeros(6), 0, 0.0, *smp[18:22]],
        "_displacement": [m.body_q, m.body_q, m.body_radius, f2, f2, np.zeros(0), 1, 1,
                          np.zeros(2)],
        "_check_moved": [h, np.zeros(2), 1, 1e-7, 1],
        "_reset_halt": [h],
        "_renew_corners": [sim.vert_pos, m.vert_point, m.seg_a, m.seg_b, m.seg_next,
                           m.seg_prev, i1, 1, sim.seg_corner],
    }  # fmt: skip


def rebuild_arguments() -> dict:
    """Arguments of a real call of each rebuild kernel (their types), from a small model."""
    _, sim = assembly(3, 3, True, perturb=False)
    m = sim.model
    i1, f1, u1 = np.zeros(1, np.int64), np.zeros(1), np.zeros(1, np.uint8)
    ci, cf, cs = np.zeros((3, 4), np.int64), np.zeros((10, 4)), np.zeros((3, 4), np.uint8)
    gf, gi = np.zeros(3), np.zeros(2, np.int64)
    pos, vp = sim.node_pos, sim.vert_pos
    segs = (m.seg_a, m.seg_b)
    return {
        "_box_blocks": [vp, 1, np.zeros((1, 4))],
        "_grid": [np.zeros((1, 4)), 1, 1e-6, 1e-5, 0.0, gf, gi],
        "_bin_cells": [vp, *segs, 1, 1e-6, 1e-5, 0.0, gf, gi, i1, i1, i1, True],
        "_scan_pairs": [pos, 1, m.node_body, vp, *segs, m.seg_body, 1e-6, 1e-5, 0.0, i1, i1,
                        gf, gi, i1, True, ci, f1],
        "_clear": [u1, 1],
        "_carry_over": [ci, f1, 1, 4, ci, cf, cs, 1, u1, ci, cf, cs, pos, vp, *segs,
                        m.node_weight, m.node_body, m.body_kind, i1, 1e-7, -1.0, 1.0, i1],
        "_flags": [ci, cf, cs, 1, np.zeros(1, np.bool_), -1.0, pos, vp, *segs, m.seg_next,
                   m.seg_prev, ci, cf, cs, 1, u1, i1, i1],
        "_compact_index": [i1, i1, 1, i1, i1],
        "_place": [ci, cf, cs, i1, 1, ci, cf, cs, i1, 1, 4, ci, cf, cs],
        "_count_live_missing": [ci, cf, cs, 1, ci, 1, 4, i1],
        "_take_dropped": [ci, cf, i1, 1, i1, i1, f1],
        "_node_ranges": [ci, 1, 1, i1],
        "_bond_damage": [i1, 1, cf, cs, f1],
        "_count_touching": [pos, vp, *segs, m.seg_next, m.seg_prev, i1, i1, f1, 1, i1],
    }  # fmt: skip


def step_bound_arguments() -> dict:
    """Arguments of a real call of each step-bound kernel (their types)."""
    run = _small_shear()
    sim, m = run.sim, run.model
    c = sim.contacts
    i1, f1, u1 = np.zeros(1, np.int64), np.zeros(1), np.zeros(1, np.uint8)
    f2, f3 = np.zeros((1, 2)), np.zeros((1, 3))
    own = np.zeros((1, 4), np.int64)
    terms = np.zeros((1, 2, 4, 3))
    return {
        "_fem_corner_sums": [m.tri, m.tri_dndx, m.tri_area, m.tri_lam, m.tri_mu, True,
                             m.point_q, m.point_invm, 1, np.zeros((1, 6))],
        "_point_rows": [i1, i1, i1, np.zeros((1, 6)), m.tri_beta, m.point_invm,
                        m.point_alpha, m.point_dashpot, 1, f2, f2],
        "_sqrt_invm": [m.body_invm, m.point_invm, 1, 1, f3, f1],
        "_spring_terms": [m.body_q, m.vert_body, m.vert_point, sim.vert_pos, sim.vert_invm,
                          sim.node_pos, sim.node_invm, m.node_weight, m.node_seg, m.node_xi,
                          m.seg_a, m.seg_b, c.node, c.seg, c.t, c.lost, c.law, c.w, c.shift, 1,
                          sim.law, m.spring_a, m.spring_b, m.spring_l0, m.spring_ea, 0, f3, f1,
                          1, own, i1, terms, terms, u1],
        "_count_terms": [own, i1, 1, i1, True, i1, i1, i1],
        "_sort_lists": [i1, 1, i1],
        "_owner_rows": [i1, i1, terms, terms, u1, 1, 1, 1, f3, f3, f2, f2],
        "_row_max": [f3, f3, f2, f2, 1, 1, f2],
        "_zero_rows": [f3, f3, 1],
    }  # fmt: skip


def ptx() -> dict:
    """Compile every kernel for sm_90 (numba-cuda asks the current device for the compute
    capability of device functions; without a device it is given 9.0 here)."""
    import types

    import numba
    import numba.cuda.dispatcher as dispatcher
    from numba import cuda

    dispatcher.get_current_device = lambda: types.SimpleNamespace(compute_capability=(9, 0))
    from labquake.solver.contact import _cuda_kernels as K

    _, sim = assembly(4, 3, True)
    m = sim.model
    c = sim.contacts
    arrays = list(c.kernel_arrays())
    del arrays[1]  # c_body: not a kernel argument
    i8 = np.zeros(1, np.int64)
    f82 = np.zeros((1, K.REC_F))
    i82 = np.zeros((1, K.REC_I), np.int64)
    args = [sim.node_pos, sim.node_vel, sim.node_invm, m.node_weight, sim.vert_pos, sim.vert_vel,
            sim.vert_invm, m.seg_a, m.seg_b, m.seg_next, m.seg_prev, sim.seg_corner, *arrays,
            c.n, sim.law, np.zeros((0, 4)), False, True, f82, i82]  # fmt: skip
    args = [np.zeros(3), *args]  # the halt array first
    inc = K.contact_incidence(m.seg_a, m.seg_b, sim.node_va, sim.node_vb, sim.vert_pos.shape[0])
    blk = np.zeros((1, 10))
    calls = {
        "_update_contacts": args,
        "_count_segments": [i8, f82, 1, i8],
        "_block_scan": [i8, 1, i8, i8, True],
        "_fill_segments": [i8, f82, 1, i8, i8, i8],
        "_sort_segment_lists": [i8, 1, i8],
        "_rank_segments": [i8, f82, 1, i8, i8, i8],
        "_tile_totals": [i8, 1, i8],
        "_tile_pointers": [i8, 1, i8, i8, i8, True],
        "_gather_nodes": [i8, 1, f82, sim.node_f],
        "_gather_vertices": [
            inc.vseg_ptr,
            inc.vseg_seg,
            inc.vseg_end,
            inc.vnode_ptr,
            inc.vnode_node,
            inc.vnode_end,
            m.node_xi,
            i8,
            i8,
            f82,
            i8,
            1,
            sim.vert_f,
        ],
        "_energy_blocks": [f82, i82, 1, blk, i8, blk, i8],
        "_sum_blocks": [np.zeros(3), blk, i8, 1, True, sim.acc, i8],
    }
    from labquake.solver.continuum import _cuda_kernels as F

    tri = np.zeros((1, 3), np.int64)
    f2 = np.zeros((1, 2))
    f1 = np.zeros(1)
    fem_calls = {
        "_update_elements": [
            tri,
            np.zeros((1, 3, 2)),
            f1,
            f1,
            f1,
            f1,
            True,
            f2,
            f2,
            1,
            np.zeros((1, F.REC_FEM)),
        ],
        "_gather_points": [f1, i8, i8, i8, np.zeros((1, F.REC_FEM)), 1, f2, f2],
        "_energy_blocks": [np.zeros((1, F.REC_FEM)), 1, f1],
        "_sum_blocks": [f1, 1, f1],
    }
    from labquake.solver.integration import _cuda_kernels as S

    run_args = time_loop_arguments()
    sizes = {}
    codes = {}
    for name, values in run_args.items():
        sig = tuple(numba.typeof(v) for v in values)
        code, _ = cuda.compile_ptx(getattr(S, name).py_func, sig, cc=(9, 0))
        sizes[f"integration.{name}"] = len(code)
        codes[f"integration.{name}"] = code
    from labquake.solver.contact import _cuda_rebuild as R

    for name, values in rebuild_arguments().items():
        sig = tuple(numba.typeof(v) for v in values)
        code, _ = cuda.compile_ptx(getattr(R, name).py_func, sig, cc=(9, 0))
        sizes[f"rebuild.{name}"] = len(code)
        codes[f"rebuild.{name}"] = code
    from labquake.solver.integration import _cuda_time_step as T

    for name, values in step_bound_arguments().items():
        sig = tuple(numba.typeof(v) for v in values)
        code, _ = cuda.compile_ptx(getattr(T, name).py_func, sig, cc=(9, 0))
        sizes[f"time_step.{name}"] = len(code)
        codes[f"time_step.{name}"] = code
    for module, table in ((K, calls), (F, fem_calls)):
        for name, values in table.items():
            sig = tuple(numba.typeof(v) for v in values)
            code, _ = cuda.compile_ptx(getattr(module, name).py_func, sig, cc=(9, 0))
            key = f"{module.__name__.split('.')[-2]}.{name}"
            sizes[key] = len(code)
            codes[key] = code
    return {"ptx_bytes": sizes, "resources": _resources(codes)}


def _resources(codes: dict) -> dict | None:
    """Registers per thread, spilled bytes and static shared memory of each kernel, from
    ``ptxas -v`` for sm_90 (None where the CUDA toolkit's assembler is not installed)."""
    import re
    import shutil
    import subprocess
    import tempfile
    from pathlib import Path

    ptxas = shutil.which("ptxas")
    if ptxas is None:
        try:
            import nvidia.cuda_nvcc as nvcc  # the pip wheel of the CUDA compiler

            found = Path(next(iter(nvcc.__path__))) / "bin" / "ptxas"
            ptxas = str(found) if found.exists() else None
        except ImportError:
            ptxas = None
    if ptxas is None:
        return None
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, code in codes.items():
            src = Path(tmp) / "k.ptx"
            src.write_text(code)
            proc = subprocess.run([ptxas, "-v", "-arch=sm_90", str(src), "-o",
                                   str(Path(tmp) / "k.cubin")], capture_output=True,
                                  text=True, check=True)  # fmt: skip
            info = proc.stderr
            regs = [int(x) for x in re.findall(r"Used (\d+) registers", info)]
            spill = [int(x) for x in re.findall(r"(\d+) bytes spill stores", info)]
            smem = [int(x) for x in re.findall(r"(\d+) bytes smem", info)]
            out[name] = {"registers": max(regs, default=0), "spill_bytes": max(spill, default=0),
                         "shared_bytes": max(smem, default=0)}  # fmt: skip
    return out


if __name__ == "__main__":
    mode = sys.argv[1]
    # thread switches every 50 us rather than Python's 5 ms: each simulated thread is a
    # Python thread, and a barrier is held until every thread of the block has been
    # switched to, so the kernels with barriers (prefix sums, the rigid groups' blocks)
    # run about ten times faster; the threads also interleave far more often than at
    # 5 ms, a harder test of the kernels' synchronisation
    sys.setswitchinterval(5e-5)
    print(json.dumps(simulate() if mode == "simulate" else ptx()))
