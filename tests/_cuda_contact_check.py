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


def assembly(nx, ny, plates, seed=5):
    """Bonded grains perturbed so that bonds are loaded, damaged and some broken."""
    d = 100e-6
    model = build_model(generate_tessellation(nx * d, ny * d, d, seed=seed), 2700.0,
                        plates=plates)  # fmt: skip
    czm = CZMParams(3.92e15 * 10e-6 / d, 50e6, 10e6, 0.2e-6 * d / 10e-6, 0.4e-6 * d / 10e-6)
    sim = Simulation(model, czm, 1e-12, lost_drop=None)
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
        for _ in range(steps):
            damp_cpu = np.zeros((c.law.shape[0], 4)) if split else np.zeros((0, 4))
            damp_dev = damp_cpu.copy()
            seg_before = cpu_state[2][: c.n].copy()
            ref = _cpu(sim, cpu_state, damp_cpu, energy)
            got = _call(contact_forces_device, sim, dev_state, damp_dev, energy,
                        (sim.node_va, sim.node_vb, m.node_xi))  # fmt: skip
            step = {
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
    inc = K.contact_incidence(m.seg_a, m.seg_b, sim.node_va, sim.node_vb, sim.vert_pos.shape[0])
    blk = np.zeros((1, 10))
    calls = {
        "_update_contacts": args,
        "_count_segments": [i8, f82, 1, i8],
        "_chunk_sums": [i8, 1, i8],
        "_scan_chunks": [i8, 1],
        "_chunk_prefix": [i8, 1, i8, i8, i8],
        "_fill_segments": [i8, f82, 1, i8, i8, i8],
        "_sort_segment_lists": [i8, 1, i8],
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
            sim.node_f,
            1,
            sim.vert_f,
        ],
        "_energy_blocks": [f82, i82, 1, blk, i8],
        "_sum_blocks": [blk, i8, 1, True, sim.acc, i8],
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
        "_gather_points": [i8, i8, i8, np.zeros((1, F.REC_FEM)), 1, f2, f2],
        "_energy_blocks": [np.zeros((1, F.REC_FEM)), 1, f1],
        "_sum_blocks": [f1, 1, f1],
    }
    sizes = {}
    for module, table in ((K, calls), (F, fem_calls)):
        for name, values in table.items():
            sig = tuple(numba.typeof(v) for v in values)
            code, _ = cuda.compile_ptx(getattr(module, name).py_func, sig, cc=(9, 0))
            sizes[f"{module.__name__.split('.')[-2]}.{name}"] = len(code)
    return {"ptx_bytes": sizes}


if __name__ == "__main__":
    mode = sys.argv[1]
    print(json.dumps(simulate() if mode == "simulate" else ptx()))
