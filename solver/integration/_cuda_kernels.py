"""All the forces of a step on the CUDA device (:class:`DeviceForces`): the CPU's
:func:`~labquake.solver.integration._dynamics_kernels.compute_forces`, by categories, with
the same order of every sum.

On the device, in turn: vertices from their owners and nodes from their segments (pure
maps, one thread each); the contact forces (:mod:`~labquake.solver.contact._cuda_kernels`);
the contacts' vertex forces, the follower pressures and the membrane strips gathered to
their owners — a rigid body with the moment about its reference point, or a deformable
point — each owner summing its terms in the CPU's order through a static incidence; the
finite elements (:mod:`~labquake.solver.continuum._cuda_kernels`); the absorbing forces
and the global damping with the categories' zeroing, one row a thread.  No float is added
atomically; under numba's CUDA simulator the forces are the CPU's bits.

The model's fixed arrays and incidences go to the device once (``DeviceForces(sim)``),
its parameters at each call (:meth:`DeviceForces.set_loads`).  :class:`DeviceStepper` runs
the time loop there, the contact list and its rebuild included
(:class:`~labquake.solver.contact._cuda_rebuild.DeviceRebuild`), reading the device once
per batch of steps.
"""

from __future__ import annotations

import time

import numpy as np
from numba import cuda

from ..contact._cuda_kernels import (
    SIMULATOR,
    THREADS,
    Scratch,
    _blocks,
    _host,
    contact_forces_device,
    contact_incidence,
    node_ranges,
    running,
)
from ..contact._cuda_rebuild import DeviceHistory, DeviceRebuild
from ..contact._kernels import ACC_FEM, ACC_STRIP, STRAIN_BLOCK, SUM_GROUP
from ..contact.history import RebuildReport
from ..continuum._cuda_kernels import (
    REC_FEM,
    _gather_points,
    _update_elements,
    point_incidence,
)
from ..continuum._cuda_kernels import (
    _energy_blocks as _fem_energy_blocks,
)
from ..continuum._kernels import absorbing_force
from ._cuda_time_step import DeviceStepBound
from ._dynamics_kernels import (
    ACC_BOND,
    ACC_ELASTIC,
    CAT_ABSORB,
    CAT_CONTACT,
    CAT_DAMPING,
    CAT_EXTERNAL,
    CAT_FEM,
    CAT_GLOBAL,
    CAT_STRIP,
    CAT_VISCOUS,
    N_LAWS,
    SERVO_EVERY,
    W_ABSORB_REF,
    W_BOND,
    W_BOUNDARY,
    WORK_BLOCK,
    _displacement_range,
    _drift_range,
    _kick_total_range,
    _update_nodes_range,
    _update_vertices_range,
    _work_and_kick_range,
    absorb_reference_range,
    kinetic_energy,
    pressure_force,
    servo_point_force,
    servo_velocity,
    servo_work,
    strip_force,
    update_corner_bounds,
)
from ._station_kernels import check_emptied, frame_of_moments, sample_station

__all__ = ["DeviceForces", "DeviceStepper", "owner_incidence"]


@cuda.jit
def _update_vertices(
    body_q, body_v, body_invm, vert_body, vert_local, vert_point, point_q, point_v,
    point_invm, n_vert, vert_pos, vert_vel, vert_invm,
):  # fmt: skip
    """The CPU's vertex update (``_update_vertices_range``), one vertex per thread."""
    i = cuda.grid(1)
    if i < n_vert:
        _update_vertices_range(
            i, i + 1, _host(body_q), _host(body_v), _host(body_invm), _host(vert_body),
            _host(vert_local), _host(vert_point), _host(point_q), _host(point_v),
            _host(point_invm), _host(vert_pos), _host(vert_vel), _host(vert_invm),
        )  # fmt: skip


@cuda.jit
def _update_nodes(
    node_va, node_vb, node_xi, vert_pos, vert_vel, vert_invm, n_nodes, node_pos, node_vel,
    node_invm,
):  # fmt: skip
    """The CPU's node update (``_update_nodes_range``), one node per thread."""
    n = cuda.grid(1)
    if n < n_nodes:
        _update_nodes_range(
            n, n + 1, _host(node_va), _host(node_vb), _host(node_xi), _host(vert_pos),
            _host(vert_vel), _host(vert_invm), _host(node_pos), _host(node_vel),
            _host(node_invm),
        )  # fmt: skip


@cuda.jit
def _start_forces(
    halt, body_fcat, point_fcat, n_bodies, n_points, absorb, point_alpha, point_dashpot,
    point_vref, point_vref_src, c, body_v, body_invm, point_v, point_invm,
):  # fmt: skip
    """One row a thread, the bodies then the points: every force category zeroed, then
    the forces of the row's own state: the absorbing force of a point (the CPU's
    ``absorbing_force``, where ``absorb``) and the global damping ``-c v / invm`` of each
    free degree of freedom (where ``c > 0``)."""
    i = cuda.grid(1)
    if halt[0] != 0.0:
        return
    if i < n_bodies:
        for j in range(body_fcat.shape[1]):
            for k in range(body_fcat.shape[2]):
                body_fcat[i, j, k] = 0.0
        if c > 0.0:
            for d in range(3):
                if body_invm[i, d] > 0.0:
                    body_fcat[i, CAT_GLOBAL, d] = -c * body_v[i, d] / body_invm[i, d]
    elif i < n_bodies + n_points:
        p = i - n_bodies
        for j in range(point_fcat.shape[1]):
            for k in range(point_fcat.shape[2]):
                point_fcat[p, j, k] = 0.0
        if absorb:
            applies, fx, fy = absorbing_force(
                p, _host(point_alpha), _host(point_dashpot), _host(point_v), _host(point_vref),
                _host(point_vref_src), _host(point_invm),
            )  # fmt: skip
            if applies:
                point_fcat[p, CAT_ABSORB, 0] = fx
                point_fcat[p, CAT_ABSORB, 1] = fy
        if c > 0.0 and point_invm[p] > 0.0:
            for d in range(2):
                point_fcat[p, CAT_GLOBAL, d] = -c * point_v[p, d] / point_invm[p]


@cuda.jit
def _pressure_records(
    press_seg, press_p, seg_a, seg_b, seg_next, seg_prev, vert_point, vert_pos, n_press, rec,
):  # fmt: skip
    """Each pressure segment's force on each of its two vertices (the CPU's
    ``pressure_force``)."""
    k = cuda.grid(1)
    if k >= n_press:
        return
    _, _, fx, fy = pressure_force(
        k, _host(press_seg), _host(press_p), _host(seg_a), _host(seg_b), _host(seg_next),
        _host(seg_prev), _host(vert_point), _host(vert_pos),
    )  # fmt: skip
    rec[2 * k, 0] = fx
    rec[2 * k, 1] = fy
    rec[2 * k + 1, 0] = fx
    rec[2 * k + 1, 1] = fy


@cuda.jit
def _strip_records(spring_a, spring_b, spring_l0, spring_ea, vert_pos, n_springs, rec, energy):
    """Each strip spring's force on its two vertices and its strain energy (the CPU's
    ``strip_force``)."""
    k = cuda.grid(1)
    if k >= n_springs:
        return
    _, _, fx, fy, e = strip_force(k, _host(spring_a), _host(spring_b), _host(spring_l0),
                                  _host(spring_ea), _host(vert_pos))  # fmt: skip
    energy[k] = e
    rec[2 * k, 0] = fx
    rec[2 * k, 1] = fy
    rec[2 * k + 1, 0] = -fx
    rec[2 * k + 1, 1] = -fy


@cuda.jit(device=True)
def _gather_one(own_ptr, own_rec, rec_vert, rec, col, cat, n_bodies, o, body_q, vert_pos,
                body_fcat, point_fcat):  # fmt: skip
    if o < n_bodies:
        f0 = body_fcat[o, cat, 0]
        f1 = body_fcat[o, cat, 1]
        f2 = body_fcat[o, cat, 2]
        for k in range(own_ptr[o], own_ptr[o + 1]):
            r = own_rec[k]
            v = rec_vert[r]
            fx = rec[r, col]
            fy = rec[r, col + 1]
            f0 += fx
            f1 += fy
            f2 += (vert_pos[v, 0] - body_q[o, 0]) * fy - (vert_pos[v, 1] - body_q[o, 1]) * fx
        body_fcat[o, cat, 0] = f0
        body_fcat[o, cat, 1] = f1
        body_fcat[o, cat, 2] = f2
    else:
        p = o - n_bodies
        f0 = point_fcat[p, cat, 0]
        f1 = point_fcat[p, cat, 1]
        for k in range(own_ptr[o], own_ptr[o + 1]):
            r = own_rec[k]
            f0 += rec[r, col]
            f1 += rec[r, col + 1]
        point_fcat[p, cat, 0] = f0
        point_fcat[p, cat, 1] = f1


@cuda.jit
def _gather_owners(
    halt, own_ptr, own_rec, rec_vert, rec, col, cat, col2, cat2, n_bodies, n_owners, body_q,
    vert_pos, body_fcat, point_fcat,
):  # fmt: skip
    """Each owner (bodies, then points) adds its records' forces ``rec[:, col:col + 2]``
    to its category ``cat``, in record order (the CPU's order), a body with the moment
    about its reference point; then, where ``cat2 >= 0``, ``rec[:, col2:col2 + 2]`` to
    ``cat2`` (two categories of the same records in one launch)."""
    o = cuda.grid(1)
    if o >= n_owners or halt[0] != 0.0:
        return
    _gather_one(own_ptr, own_rec, rec_vert, rec, col, cat, n_bodies, o, body_q, vert_pos,
                body_fcat, point_fcat)  # fmt: skip
    if cat2 >= 0:
        _gather_one(own_ptr, own_rec, rec_vert, rec, col2, cat2, n_bodies, o, body_q,
                    vert_pos, body_fcat, point_fcat)  # fmt: skip


@cuda.jit
def _sum_in_blocks(values, n, blk):
    k = cuda.grid(1)
    if k * STRAIN_BLOCK < n:
        s = 0.0
        for i in range(k * STRAIN_BLOCK, min((k + 1) * STRAIN_BLOCK, n)):
            s += values[i]
        blk[k] = s


@cuda.jit
def _store_sum(halt, blk, n_blocks, acc, where):
    if cuda.grid(1) == 0 and halt[0] == 0.0:
        s = 0.0
        for k in range(n_blocks):
            s += blk[k]
        acc[where] = s


def owner_incidence(rec_vert, vert_body, vert_point, n_bodies, n_points):
    """CSR over owners (the bodies, then the points) of the records ``rec_vert`` (the
    vertex each record's force acts on), in record order: ``(own_ptr, own_rec)``."""
    rec_vert = np.asarray(rec_vert, np.int64)
    point = np.asarray(vert_point, np.int64)[rec_vert]
    owner = np.where(point >= 0, n_bodies + point, np.asarray(vert_body, np.int64)[rec_vert])
    n_owners = n_bodies + n_points
    order = np.argsort(owner, kind="stable")
    ptr = np.zeros(n_owners + 1, np.int64)
    np.cumsum(np.bincount(owner, minlength=n_owners), out=ptr[1:])
    return ptr, order.astype(np.int64)


class DeviceForces:
    """The forces of a :class:`~labquake.solver.integration.dynamics.Simulation`'s state,
    computed on the CUDA device with the CPU kernel's order of every sum.

    ``DeviceForces(sim)`` uploads the model's fixed arrays and incidences.
    :meth:`forces` computes every force category of the state held in device arrays
    (``state``: the bodies' and points' positions, velocities and inverse masses and the
    segments' corner bounds; ``contacts``: the contact list's arrays on the device);
    :meth:`compute` does it for the simulation's current host state and leaves the forces
    in :attr:`body_fcat`, :attr:`point_fcat`, the accumulator in :attr:`acc` and the
    contacts' updated state in the simulation's own arrays.  Split damping is not
    supported yet (``ValueError``).
    """

    def __init__(self, sim):
        if sim.damping != "explicit":
            raise ValueError(
                f"damping is {sim.damping!r}; the CUDA device supports 'explicit' only"
            )
        self.sim = sim
        m = sim.model
        self.n_bodies = m.n_bodies
        self.n_points = m.n_points
        n_vert = sim.vert_pos.shape[0]
        self.n_vert = n_vert
        self.n_nodes = sim.node_pos.shape[0]
        up = cuda.to_device
        self.fixed = {
            name: up(np.ascontiguousarray(a))
            for name, a in (
                ("vert_body", m.vert_body), ("vert_local", m.vert_local),
                ("vert_point", m.vert_point), ("node_va", sim.node_va),
                ("node_vb", sim.node_vb), ("node_xi", m.node_xi), ("node_w", m.node_weight),
                ("seg_a", m.seg_a), ("seg_b", m.seg_b), ("seg_next", m.seg_next),
                ("seg_prev", m.seg_prev), ("law", sim.law), ("tri", m.tri),
                ("tri_dndx", m.tri_dndx), ("tri_area", m.tri_area), ("tri_lam", m.tri_lam),
                ("tri_mu", m.tri_mu), ("tri_beta", m.tri_beta), ("point_alpha", m.point_alpha),
                ("point_dashpot", m.point_dashpot), ("point_vref", m.point_vref),
                ("point_vref_src", m.point_vref_src), ("spring_a", m.spring_a),
                ("spring_b", m.spring_b), ("spring_l0", m.spring_l0),
                ("spring_ea", m.spring_ea), ("press_seg", sim.press_seg),
                ("press_p", sim.press_p), ("no_damp", np.zeros((0, 4))),
            )
        }  # fmt: skip
        inc = contact_incidence(m.seg_a, m.seg_b, sim.node_va, sim.node_vb, n_vert)
        self.contact_inc = type(inc)(*(up(a) for a in vars(inc).values()))
        fem_inc = point_incidence(m.tri, m.n_points)
        self.fem_inc = tuple(up(a) for a in (fem_inc.ptr, fem_inc.el, fem_inc.corner))
        # records gathered to owners: the contacts' vertex forces (one per vertex), the
        # pressures and the strips (two per entry: end a, then end b)
        verts = np.arange(n_vert)
        press = np.stack([m.seg_a[sim.press_seg], m.seg_b[sim.press_seg]], 1).reshape(-1)
        strips = np.stack([m.spring_a, m.spring_b], 1).reshape(-1)
        self.gathers = {}
        for name, rec_vert in (("contact", verts), ("pressure", press), ("strip", strips)):
            ptr, order = owner_incidence(rec_vert, m.vert_body, m.vert_point, m.n_bodies,
                                         m.n_points)  # fmt: skip
            self.gathers[name] = (up(ptr), up(order), up(rec_vert.astype(np.int64)),
                                  int(rec_vert.size))  # fmt: skip
        self.n_owners = self.n_bodies + self.n_points
        self.global_damping = float(sim.global_damping)
        self.vert_pos = cuda.device_array((n_vert, 2))
        self.vert_vel = cuda.device_array((n_vert, 2))
        self.vert_invm = cuda.device_array(n_vert)
        self.node_pos = cuda.device_array((self.n_nodes, 2))
        self.node_vel = cuda.device_array((self.n_nodes, 2))
        self.node_invm = cuda.device_array(self.n_nodes)
        self.node_f = cuda.device_array((self.n_nodes, 4))
        self.vert_f = cuda.device_array((n_vert, 4))
        self.scratch = Scratch()  # the per-step arrays, kept between steps
        self._columns = {}  # the force buffers' element columns (_fem_columns)

    # the model's parameters a caller may change between two calls (materials, damping,
    # absorbing layers, strips), copied again at each call
    PARAMETERS = (
        ("tri_area", "tri_area"), ("tri_lam", "tri_lam"), ("tri_mu", "tri_mu"),
        ("tri_beta", "tri_beta"), ("point_alpha", "point_alpha"),
        ("point_dashpot", "point_dashpot"), ("point_vref", "point_vref"),
        ("point_vref_src", "point_vref_src"), ("spring_l0", "spring_l0"),
        ("spring_ea", "spring_ea"), ("node_w", "node_weight"),
    )  # fmt: skip

    def set_loads(self, press_seg, press_p, law, global_damping):
        """The follower pressures, the law table and the global damping of a run call
        (a simulation may change them between calls), and the model's parameters again
        (:attr:`PARAMETERS`: a change between calls is seen, not silently ignored)."""
        m = self.sim.model
        up = cuda.to_device
        for name, attr in self.PARAMETERS:
            host = np.ascontiguousarray(getattr(m, attr))
            dev = self.fixed[name]
            if tuple(dev.shape) == host.shape and dev.dtype == host.dtype:
                if host.size:
                    dev.copy_to_device(host)
            else:
                self.fixed[name] = up(host)
        self.fixed["press_seg"] = up(np.ascontiguousarray(press_seg))
        self.fixed["press_p"] = up(np.ascontiguousarray(press_p))
        self.fixed["law"] = up(np.ascontiguousarray(law))
        self.global_damping = float(global_damping)
        press = np.stack([m.seg_a[press_seg], m.seg_b[press_seg]], 1).reshape(-1)
        ptr, order = owner_incidence(press, m.vert_body, m.vert_point, m.n_bodies, m.n_points)
        self.gathers["pressure"] = (up(ptr), up(order), up(press.astype(np.int64)), press.size)

    def upload_state(self):
        """The simulation's moving state and contact list, as device arrays."""
        sim = self.sim
        m = sim.model
        up = cuda.to_device
        state = {
            name: up(np.ascontiguousarray(a))
            for name, a in (
                ("body_q", m.body_q), ("body_v", m.body_v), ("body_invm", m.body_invm),
                ("point_q", m.point_q), ("point_v", m.point_v), ("point_invm", m.point_invm),
                ("seg_corner", sim.seg_corner),
            )
        }  # fmt: skip
        c = sim.contacts
        contacts = [up(a) for a in c.kernel_arrays()]
        node_ptr = up(node_ranges(c.node, c.n, self.n_nodes))
        return state, contacts, c.n, node_ptr

    def update_points(self, state):
        """The vertices from their owners and the nodes from their segments (device)."""
        f = self.fixed
        s = state
        L = self.scratch.launch
        L(_update_vertices, _blocks(self.n_vert), THREADS,
            s["body_q"], s["body_v"], s["body_invm"], f["vert_body"], f["vert_local"],
            f["vert_point"], s["point_q"], s["point_v"], s["point_invm"], self.n_vert,
            self.vert_pos, self.vert_vel, self.vert_invm,
        )  # fmt: skip
        L(_update_nodes, _blocks(self.n_nodes), THREADS,
            f["node_va"], f["node_vb"], f["node_xi"], self.vert_pos, self.vert_vel,
            self.vert_invm, self.n_nodes, self.node_pos, self.node_vel, self.node_invm,
        )  # fmt: skip

    def forces(self, state, contacts, n_contacts, node_ptr, body_fcat, point_fcat, acc,
               energy, stuck, halt=None):  # fmt: skip
        """Every force category of the device state into ``body_fcat``, ``point_fcat``
        (device arrays, overwritten), the energies into ``acc`` (device); the walks that
        hit their limit added to ``stuck`` (device, one int64).  Nothing that outlives the
        step is written once ``halt[0]`` is set (a device array; see
        :func:`~labquake.solver.contact._cuda_kernels.running`)."""
        sim = self.sim
        m = sim.model
        f = self.fixed
        s = state
        if halt is None:
            halt = running(self.scratch)
        L = self.scratch.launch
        self.update_points(s)
        contact_forces_device(
            self.node_pos, self.node_vel, self.node_invm, f["node_w"], self.vert_pos,
            self.vert_vel, self.vert_invm, f["seg_a"], f["seg_b"], f["seg_next"],
            f["seg_prev"], s["seg_corner"], *contacts, n_contacts, f["law"], f["no_damp"],
            self.node_f, self.vert_f, acc, bool(energy), f["node_va"], f["node_vb"],
            f["node_xi"], incidence=self.contact_inc, node_ptr=node_ptr, stuck_out=stuck,
            scratch=self.scratch, halt=halt, node_forces=False,
        )  # fmt: skip
        n_tri = m.tri.shape[0]
        L(_start_forces, _blocks(self.n_owners), THREADS,
            halt, body_fcat, point_fcat, self.n_bodies, self.n_points, n_tri > 0,
            f["point_alpha"], f["point_dashpot"], f["point_vref"], f["point_vref_src"],
            self.global_damping, s["body_v"], s["body_invm"], s["point_v"], s["point_invm"],
        )  # fmt: skip
        g = self.gathers
        self._gather(halt, g["contact"], self.vert_f, s, body_fcat, point_fcat, 0, CAT_CONTACT,
                     2, CAT_DAMPING)  # fmt: skip
        n_press = f["press_seg"].shape[0]
        if n_press:
            rec = self.scratch.get("pressure_rec", 2 * n_press, (2,))
            L(_pressure_records, _blocks(n_press), THREADS,
                f["press_seg"], f["press_p"], f["seg_a"], f["seg_b"], f["seg_next"],
                f["seg_prev"], f["vert_point"], self.vert_pos, n_press, rec,
            )  # fmt: skip
            self._gather(halt, g["pressure"], rec, s, body_fcat, point_fcat, 0, CAT_EXTERNAL)
        n_springs = m.spring_a.shape[0]
        if n_springs:
            rec = self.scratch.get("strip_rec", 2 * n_springs, (2,))
            energy_k = self.scratch.get("strip_energy", n_springs)
            L(_strip_records, _blocks(n_springs), THREADS,
                f["spring_a"], f["spring_b"], f["spring_l0"], f["spring_ea"], self.vert_pos,
                n_springs, rec, energy_k,
            )  # fmt: skip
            self._gather(halt, g["strip"], rec, s, body_fcat, point_fcat, 0, CAT_STRIP)
            if energy:  # (the strain energies only where wanted: the call's last step)
                self._block_sum(halt, energy_k, n_springs, acc, ACC_STRIP)
        elif energy:
            L(_store_sum, 1, 1, halt, acc, 0, acc, ACC_STRIP)  # an empty sum: 0
        if n_tri:
            rec = self.scratch.get("fem_rec", n_tri, (REC_FEM,))
            L(_update_elements, _blocks(n_tri), THREADS,
                f["tri"], f["tri_dndx"], f["tri_area"], f["tri_lam"], f["tri_mu"],
                f["tri_beta"], bool(m.corotational), s["point_q"], s["point_v"], n_tri, rec,
            )  # fmt: skip
            L(_gather_points, _blocks(self.n_points), THREADS,
                halt, *self.fem_inc, rec, self.n_points, *self._fem_columns(point_fcat),
            )  # fmt: skip
            if energy:
                n_blocks = (n_tri + STRAIN_BLOCK - 1) // STRAIN_BLOCK
                blk = self.scratch.get("fem_energy_blk", n_blocks)
                L(_fem_energy_blocks, _blocks(n_blocks), THREADS, rec, n_tri, blk)
                L(_store_sum, 1, 1, halt, blk, n_blocks, acc, ACC_FEM)

    def compute(self) -> int:
        """Every force category at the simulation's current host state (see the class)."""
        sim = self.sim
        state, contacts, n, node_ptr = self.upload_state()
        body_fcat = cuda.device_array(sim.body_fcat.shape)
        point_fcat = cuda.device_array(sim.point_fcat.shape)
        acc = cuda.to_device(sim.acc.copy())
        stuck = cuda.to_device(np.zeros(1, np.int64))
        self.forces(state, contacts, n, node_ptr, body_fcat, point_fcat, acc, True, stuck)
        self.body_fcat = body_fcat.copy_to_host()
        self.point_fcat = point_fcat.copy_to_host()
        self.acc = acc.copy_to_host()
        for a, d in zip(sim.contacts.kernel_arrays(), contacts, strict=True):
            a[...] = d.copy_to_host()
        return int(stuck.copy_to_host()[0])

    def _gather(self, halt, gather, rec, s, body_fcat, point_fcat, col, cat, col2=0,
                cat2=-1):  # fmt: skip
        ptr, order, rec_vert, n_rec = gather
        if n_rec == 0:
            return
        L = self.scratch.launch
        L(_gather_owners, _blocks(self.n_owners), THREADS,
            halt, ptr, order, rec_vert, rec, col, cat, col2, cat2, self.n_bodies, self.n_owners,
            s["body_q"], self.vert_pos, body_fcat, point_fcat,
        )  # fmt: skip

    def _fem_columns(self, point_fcat) -> tuple:
        """The elastic and viscous columns of ``point_fcat``, the same two views each step
        of the two buffers (a launch with new views would prepare its arguments again)."""
        views = self._columns.get(id(point_fcat))
        if views is None:
            if len(self._columns) == 2:  # (a call's new buffers: the last call's let go)
                self._columns.clear()
            views = (point_fcat, point_fcat[:, CAT_FEM, :], point_fcat[:, CAT_VISCOUS, :])
            self._columns[id(point_fcat)] = views  # (held: the id is no other array's)
        return views[1:]

    def _block_sum(self, halt, values, n, acc, where):
        n_blocks = (n + STRAIN_BLOCK - 1) // STRAIN_BLOCK
        blk = self.scratch.get(f"blocks_{where}", n_blocks)
        L = self.scratch.launch
        L(_sum_in_blocks, _blocks(n_blocks), THREADS, values, n, blk)
        L(_store_sum, 1, 1, halt, blk, n_blocks, acc, where)


# -- the time loop ------------------------------------------------------------------------
ROWS = 32  # rows (bodies or points) per thread of the range kernels


@cuda.jit
def _first_kick(halt, fcat, invm_dof, vel, half, n_rows):
    """:func:`~labquake.solver.integration._dynamics_kernels._kick`, one row per thread."""
    i = cuda.grid(1)
    if i < n_rows and halt[0] == 0.0:
        for d in range(vel.shape[1]):
            if invm_dof[i, d] > 0.0:
                f = 0.0
                for cat in range(fcat.shape[1]):
                    f += fcat[i, cat, d]
                vel[i, d] += half * f * invm_dof[i, d]


@cuda.jit
def _kick_total(halt, f_total, invm_dof, vel, half, n_rows, f_total2, invm_dof2, vel2,
                n_rows2):  # fmt: skip
    """The CPU's ``_kick_total_range`` by ranges of ROWS rows: the bodies' ranges, then the
    points' (one launch for both)."""
    j = cuda.grid(1)
    nb = (n_rows + ROWS - 1) // ROWS
    if halt[0] != 0.0:
        return
    if j < nb:
        _kick_total_range(j * ROWS, min((j + 1) * ROWS, n_rows), _host(f_total),
                          _host(invm_dof), _host(vel), half)  # fmt: skip
    elif (j - nb) * ROWS < n_rows2:
        k = j - nb
        _kick_total_range(k * ROWS, min((k + 1) * ROWS, n_rows2), _host(f_total2),
                          _host(invm_dof2), _host(vel2), half)  # fmt: skip


@cuda.jit
def _drift(halt, q, v, dt, n_rows, q2, v2, n_rows2):
    """The CPU's ``_drift_range`` by ranges of ROWS rows: the bodies', then the points'."""
    j = cuda.grid(1)
    nb = (n_rows + ROWS - 1) // ROWS
    if halt[0] != 0.0:
        return
    if j < nb:
        _drift_range(j * ROWS, min((j + 1) * ROWS, n_rows), _host(q), _host(v), dt)
    elif (j - nb) * ROWS < n_rows2:
        k = j - nb
        _drift_range(k * ROWS, min((k + 1) * ROWS, n_rows2), _host(q2), _host(v2), dt)


# threads of a block whose threads read a list a block at a time into shared memory for
# one thread to add in the CPU's order (a rigid group, :func:`_rigid_row`, and so the
# step's close; the servo; a station sample's frame and friction); the simulator runs each
# thread as a Python thread, so there they are few (and a list longer than that is read in
# chunks)
RIGID_THREADS = 4 if SIMULATOR else THREADS


@cuda.jit(device=True)
def _chunk_sums(x, y, z, a_s, b_s, c_s, count, arrays):
    """The block's running sums ``x`` (``y`` when ``arrays`` is 2 or more, ``z`` when 3)
    plus the first ``count`` entries of ``a_s`` (``b_s``, ``c_s``), each in order, on
    thread 0, once every thread has written its entry: a barrier on each side, so every
    thread of the block calls it.  The other threads' sums are left as they were."""
    cuda.syncthreads()
    if cuda.threadIdx.x == 0:
        for j in range(count):
            x += a_s[j]
            if arrays >= 2:
                y += b_s[j]
            if arrays == 3:
                z += c_s[j]
    cuda.syncthreads()
    return x, y, z


@cuda.jit(device=True)
def _rigid_row(row, group_ptr, group_points, group_free, point_v, point_invm):
    """The CPU's ``rigid_group`` of group ``row // 2`` in direction ``row % 2``, by one
    thread block (call it from every thread of the block, the same ``row``; at most
    THREADS threads): the threads read the group's points a block at a time into shared
    memory, where one thread adds the masses and momenta in the points' order (the CPU's
    sums, without a chain of dependent reads of global memory on one thread: a rigid plate
    has hundreds of points); then all of them write the common velocity."""
    g = row // 2
    d = row % 2
    if not group_free[g, d]:  # (the same for the whole block: no thread waits alone)
        return
    t = cuda.threadIdx.x
    width = cuda.blockDim.x
    m_s = cuda.shared.array(THREADS, np.float64)
    mv_s = cuda.shared.array(THREADS, np.float64)
    k0 = group_ptr[g]
    k1 = group_ptr[g + 1]
    mass = 0.0
    momentum = 0.0
    for base in range(k0, k1, width):
        k = base + t
        if k < k1:
            p = group_points[k]
            m = 1.0 / point_invm[p]
            m_s[t] = m
            mv_s[t] = m * point_v[p, d]
        mass, momentum, _ = _chunk_sums(mass, momentum, 0.0, m_s, mv_s, m_s,
                                        min(width, k1 - base), 2)  # fmt: skip
    if t == 0:
        m_s[0] = momentum / mass
    cuda.syncthreads()
    v = m_s[0]
    for k in range(k0 + t, k1, width):
        point_v[group_points[k], d] = v


@cuda.jit
def _rigid_groups(halt, group_ptr, group_points, group_free, point_v, point_invm):
    """One thread block per group and direction (the groups are disjoint):
    :func:`_rigid_row`."""
    if halt[0] == 0.0:
        _rigid_row(cuda.blockIdx.x, group_ptr, group_points, group_free, point_v, point_invm)


@cuda.jit
def _absorb_blocks(halt, fcat, fcat_old, point_vref, point_vref_src, point_v, dt, n_points,
                   part, group):  # fmt: skip
    """One thread per block of WORK_BLOCK points, a thread block per group of SUM_GROUP
    blocks (launched so): each thread its block's share of the absorbing forces'
    reference work (the CPU's ``absorb_reference_range``), then the group's first thread
    the group's blocks in order."""
    if halt[0] != 0.0:
        return
    t = cuda.threadIdx.x
    g = cuda.blockIdx.x
    blk = g * SUM_GROUP + t
    n_blocks = (n_points + WORK_BLOCK - 1) // WORK_BLOCK
    if blk < n_blocks:
        part[blk] = absorb_reference_range(
            blk * WORK_BLOCK, min(n_points, (blk + 1) * WORK_BLOCK), _host(fcat),
            _host(fcat_old), _host(point_vref), _host(point_vref_src), _host(point_v), dt,
        )  # fmt: skip
    cuda.syncthreads()
    if t == 0:
        w = 0.0
        for b in range(g * SUM_GROUP, min((g + 1) * SUM_GROUP, n_blocks)):
            w += part[b]
        group[g] = w


@cuda.jit
def _work_and_kick_blocks(
    halt, fcat, fcat_old, invm_dof, vel, part, group, f_total, n_rows, fcat2, fcat_old2,
    invm_dof2, vel2, part2, group2, f_total2, n_rows2, dt, half,
):  # fmt: skip
    """One thread per block of WORK_BLOCK rows, a thread block per group of SUM_GROUP
    blocks (launched so), the bodies' groups then the points': each thread the CPU's block
    of the step's work and second half kick (the same function, the same order), then the
    group's first threads one work term each over the group's blocks in order."""
    if halt[0] != 0.0:
        return
    g = cuda.blockIdx.x
    ng = ((n_rows + WORK_BLOCK - 1) // WORK_BLOCK + SUM_GROUP - 1) // SUM_GROUP
    if g < ng:
        _work_and_kick_group(g, fcat, fcat_old, invm_dof, vel, part, group, f_total, n_rows,
                             dt, half)  # fmt: skip
    else:
        _work_and_kick_group(g - ng, fcat2, fcat_old2, invm_dof2, vel2, part2, group2,
                             f_total2, n_rows2, dt, half)  # fmt: skip


@cuda.jit(device=True)
def _work_and_kick_group(g, fcat, fcat_old, invm_dof, vel, part, group, f_total, n_rows, dt,
                         half):  # fmt: skip
    t = cuda.threadIdx.x
    blk = g * SUM_GROUP + t
    n_blocks = (n_rows + WORK_BLOCK - 1) // WORK_BLOCK
    if blk < n_blocks:
        row = _host(part)[blk]
        for k in range(row.shape[0]):
            row[k] = 0.0
        _work_and_kick_range(
            blk * WORK_BLOCK, min(n_rows, (blk + 1) * WORK_BLOCK), _host(fcat),
            _host(fcat_old), _host(invm_dof), _host(vel), dt, row, half, _host(f_total),
        )  # fmt: skip
    cuda.syncthreads()  # (the group's blocks written, seen by the group's threads)
    if t < part.shape[1]:
        w = 0.0
        for b in range(g * SUM_GROUP, min((g + 1) * SUM_GROUP, n_blocks)):
            w += part[b, t]
        group[g, t] = w


@cuda.jit
def _close_step(halt, absorb_part, n_absorb, acc, part, n_blocks, part2, n_blocks2, work,
                group_ptr, group_points, group_free, point_v, point_invm):  # fmt: skip
    """The step's work, a thread per work term, each in the CPU's order: the absorbing
    forces' reference work (its groups summed in order) and the bonds' work of the step
    where the term is theirs, then the bodies' groups of blocks in order, then the points'
    (``part``, ``part2``: the groups' sums, ``n_blocks``, ``n_blocks2`` groups), in the
    first thread block; the blocks after it are the rigid groups', one per group and
    direction (:func:`_rigid_row`, the CPU's ``rigid_group`` after the second kick)."""
    if halt[0] != 0.0:
        return
    b = cuda.blockIdx.x
    if b > 0:
        _rigid_row(b - 1, group_ptr, group_points, group_free, point_v, point_invm)
        return
    for k in range(cuda.threadIdx.x, work.shape[0], cuda.blockDim.x):
        w = work[k]
        if k == W_ABSORB_REF:
            a = 0.0
            for g in range(n_absorb):
                a += absorb_part[g]
            w += a
        if k >= W_BOND and k < W_BOND + N_LAWS:
            w += acc[ACC_BOND + k - W_BOND]
        for g in range(n_blocks):
            w += part[g, k]
        for g in range(n_blocks2):
            w += part2[g, k]
        work[k] = w


@cuda.jit
def _energy_row(halt, body_v, body_invm, point_v, point_invm, acc, out):
    if cuda.grid(1) == 0 and halt[0] == 0.0:
        out[0] = kinetic_energy(_host(body_v), _host(body_invm), _host(point_v),
                                _host(point_invm))  # fmt: skip
        out[1] = acc[ACC_ELASTIC]
        frictional = 0.0
        for law_row in range(1, N_LAWS):
            frictional += acc[ACC_ELASTIC + law_row]
        out[2] = frictional
        out[3] = acc[ACC_STRIP] + acc[ACC_FEM]


@cuda.jit
def _servo(halt, point_fcat, point_v, point_invm, servo_points, servo_params, work):
    """The CPU's ``servo_update`` by one thread block (launched so, at most THREADS
    threads): the threads read the servo points' forces, then their kinetic-energy
    changes, a block at a time into shared memory, where one thread adds them in the
    points' order (the CPU's sums and their bits); then all of them set the velocity."""
    if halt[0] != 0.0:
        return
    t = cuda.threadIdx.x
    width = cuda.blockDim.x
    a_s = cuda.shared.array(THREADS, np.float64)
    b_s = cuda.shared.array(THREADS, np.float64)
    n = servo_points.shape[0]
    f = 0.0
    for base in range(0, n, width):
        k = base + t
        if k < n:
            a_s[t], b_s[t] = servo_point_force(_host(point_fcat), servo_points[k])
        cuda.syncthreads()
        if t == 0:
            for j in range(min(width, n - base)):
                f += a_s[j]
                f += b_s[j]
        cuda.syncthreads()
    if t == 0:
        a_s[0] = servo_velocity(f, _host(servo_params))
    cuda.syncthreads()
    v = a_s[0]
    cuda.syncthreads()  # (every thread has read it before the array is reused)
    w = work[W_BOUNDARY]
    for base in range(0, n, width):
        k = base + t
        if k < n:
            a_s[t] = servo_work(_host(point_invm), _host(point_v), servo_points[k], v)
        w, _, _ = _chunk_sums(w, 0.0, 0.0, a_s, a_s, a_s, min(width, n - base), 1)
    if t == 0:
        work[W_BOUNDARY] = w
    for k in range(t, n, width):
        point_v[servo_points[k], 1] = v


@cuda.jit
def _sample_frame(point_q, origin, lower_chain, upper_chain, frame):
    """The fault frame of a station sample (the CPU's ``fault_frame``) by one thread block
    (launched so, at most THREADS threads): the threads read the lower chain's points,
    then their second moments, a block at a time into shared memory, where one thread adds
    them in the chain's order (the CPU's sums and their bits)."""
    t = cuda.threadIdx.x
    width = cuda.blockDim.x
    a_s = cuda.shared.array(THREADS, np.float64)
    b_s = cuda.shared.array(THREADS, np.float64)
    c_s = cuda.shared.array(THREADS, np.float64)
    m = lower_chain.shape[0]
    cx = 0.0
    cy = 0.0
    for base in range(0, m, width):
        i = base + t
        if i < m:
            p = lower_chain[i]
            a_s[t] = point_q[p, 0]
            b_s[t] = point_q[p, 1]
        cx, cy, _ = _chunk_sums(cx, cy, 0.0, a_s, b_s, c_s, min(width, m - base), 2)
    if t == 0:
        a_s[0] = cx / m
        b_s[0] = cy / m
    cuda.syncthreads()
    cx = a_s[0]
    cy = b_s[0]
    cuda.syncthreads()  # (every thread has read them before the arrays are reused)
    sxx = 0.0
    syy = 0.0
    sxy = 0.0
    for base in range(0, m, width):
        i = base + t
        if i < m:
            p = lower_chain[i]
            dx = point_q[p, 0] - cx
            dy = point_q[p, 1] - cy
            a_s[t] = dx * dx
            b_s[t] = dy * dy
            c_s[t] = dx * dy
        sxx, syy, sxy = _chunk_sums(sxx, syy, sxy, a_s, b_s, c_s, min(width, m - base), 3)
    if t == 0:
        theta, tx, ty, nx, ny, first = frame_of_moments(
            sxx, syy, sxy, _host(point_q), _host(origin), _host(upper_chain)
        )
        frame[0] = theta
        frame[1] = tx
        frame[2] = ty
        frame[3] = nx
        frame[4] = ny
        frame[5] = first


@cuda.jit
def _sample_each(
    halt, point_q, point_v, ref_q, origin, lower_a, lower_b, lower_xi, upper_chain, upper_j,
    adj_ptr, adj_tri, adj_w, tri, dndx, lam, mu, corot, rate, slip, normal, shear, period,
    frame, n_stations, terms,
):  # fmt: skip
    """One station per thread (the CPU's ``sample_station``) into its column of the
    buffers' row; its shear and normal stress into ``terms``."""
    k = cuda.grid(1)
    if k < n_stations and halt[0] == 0.0:
        st, sn = sample_station(
            k, _host(point_q), _host(point_v), _host(ref_q), _host(origin), _host(lower_a),
            _host(lower_b), _host(lower_xi), _host(upper_chain), _host(upper_j),
            _host(adj_ptr), _host(adj_tri), _host(adj_w), _host(tri), _host(dndx), _host(lam),
            _host(mu), corot, _host(rate), _host(slip), _host(normal), _host(shear), period,
            frame[1], frame[2], frame[3], frame[4], frame[5],
        )  # fmt: skip
        terms[k, 0] = st
        terms[k, 1] = sn


@cuda.jit
def _sample_close(halt, weights, terms, n_stations, frame, k, time, buf_time, buf_theta,
                  buf_mu, buf_count):  # fmt: skip
    """The friction's sums in station order (as ``sample_stations``) by one thread block
    (launched so, at most THREADS threads): the threads read the stations' weighted
    stresses a block at a time into shared memory, where one thread adds them (the CPU's
    sums and their bits); the sample's time, angle and friction into row ``k``."""
    if halt[0] != 0.0:
        return
    t = cuda.threadIdx.x
    width = cuda.blockDim.x
    a_s = cuda.shared.array(THREADS, np.float64)
    b_s = cuda.shared.array(THREADS, np.float64)
    num = 0.0
    den = 0.0
    for base in range(0, n_stations, width):
        i = base + t
        if i < n_stations:
            a_s[t] = weights[i] * terms[i, 0]
            b_s[t] = weights[i] * terms[i, 1]
        num, den, _ = _chunk_sums(num, den, 0.0, a_s, b_s, a_s, min(width, n_stations - base),
                                  2)  # fmt: skip
    if t == 0:
        buf_time[k] = time
        buf_theta[k] = frame[0]
        buf_mu[k] = num / den if den != 0.0 else np.nan
        buf_count[0] = k + 1


@cuda.jit
def _displacement(body_q, body_q_ref, body_radius, point_q, point_q_ref, no_radius, n_b,
                  n_p, out):  # fmt: skip
    """The largest displacement since the reference, by ranges of ROWS rows (bodies, then
    points) into ``out`` (a maximum: the same value whatever the order)."""
    j = cuda.grid(1)
    nb = (n_b + ROWS - 1) // ROWS
    if j < nb:
        out[j] = _displacement_range(j * ROWS, min((j + 1) * ROWS, n_b), _host(body_q),
                                     _host(body_q_ref), _host(body_radius))  # fmt: skip
    elif (j - nb) * ROWS < n_p:
        k = j - nb
        out[j] = _displacement_range(k * ROWS, min((k + 1) * ROWS, n_p), _host(point_q),
                                     _host(point_q_ref), _host(no_radius))  # fmt: skip


@cuda.jit
def _reset_halt(halt):
    """A stretch's halt array at its start: not halted, no step, nothing moved."""
    if cuda.grid(1) == 0:
        halt[0] = 0.0
        halt[1] = 0.0
        halt[2] = 0.0


@cuda.jit(device=True)
def _max_nan(a, b):
    """The larger of two displacements, NaN if either is (numpy's ``max``)."""
    return a if (a != a or a >= b) else b


@cuda.jit
def _check_moved(halt, moved, n, limit, step):
    """The largest of the ``n`` range maxima into ``halt[2]`` (one block: a maximum is the
    same in any order); past ``limit``, the stretch halts at ``step``: ``halt[0] = 1``,
    ``halt[1] = step``, and the steps queued after it do nothing."""
    if halt[0] != 0.0:
        return
    t = cuda.threadIdx.x
    m = 0.0
    for j in range(t, n, THREADS):
        m = _max_nan(m, moved[j])
    best = cuda.shared.array(THREADS, np.float64)
    best[t] = m
    cuda.syncthreads()
    width = THREADS // 2
    while width > 0:
        if t < width:
            best[t] = _max_nan(best[t], best[t + width])
        cuda.syncthreads()
        width //= 2
    if t == 0:
        halt[2] = best[0]
        if not best[0] <= limit:  # (or NaN: the host names it)
            halt[1] = step
            halt[0] = 1.0


def _ranges(n: int) -> int:
    return max((n + ROWS - 1) // ROWS, 1)


@cuda.jit
def _renew_corners(vert_pos, vert_point, seg_a, seg_b, seg_next, seg_prev, rows, n_rows,
                   corner):  # fmt: skip
    """The CPU's ``update_corner_bounds`` of one deformable segment per thread."""
    r = cuda.grid(1)
    if r < n_rows:
        update_corner_bounds(_host(vert_pos), _host(vert_point), _host(seg_a), _host(seg_b),
                             _host(seg_next), _host(seg_prev), _host(rows)[r:r + 1],
                             _host(corner))  # fmt: skip


def _copy(dst, src) -> None:
    """A device-to-device copy of a whole array."""
    dst.copy_to_device(src)


class _DeviceSteps:
    """What :meth:`DeviceStepper.run` keeps on the device for one call."""


class DeviceStepper:
    """:meth:`~labquake.solver.integration.dynamics.Simulation.run` on the CUDA device, for
    a :class:`~labquake.solver.integration.dynamics.Simulation` with ``device="cuda"``.

    :meth:`run` does what the CPU's loop does, with the state on the device from the call's
    start to its end: velocity Verlet with every force category of :class:`DeviceForces`,
    rigid groups, the step's work by categories, the servo, the fault stations, the
    recorded energies, and the **contact rebuild** whenever a body or point has moved more
    than the rebuild distance (:class:`~labquake.solver.contact._cuda_rebuild.
    DeviceRebuild`: the vertices and nodes updated, the deformable segments' corner bounds
    renewed, the bonds' damage kept per node, the list rebuilt with its history, lost
    contacts left out and live ones kept, the node ranges of the gathers) followed by the
    stable-step check (its Gershgorin bound on the device, :class:`~labquake.solver.
    integration._cuda_time_step.DeviceStepBound`).  The host queues the steps in batches
    and reads the device once a batch (:meth:`_steps`, :meth:`_batch`; :attr:`reads`,
    :attr:`queued` and :attr:`idle` count the reads, the steps queued and those queued past
    a halt; :attr:`issue_seconds` and :attr:`wait_seconds` the host's time spent issuing
    the batches' launches and waiting for their reads), and a few counts per rebuild.
    Full station buffers come back to the host and are emptied by the sampler's
    ``on_full``; everything else comes back at the end of the call.  Each update is the
    CPU's function on the same data in the same order: under numba's CUDA simulator the
    run is the CPU run bit for bit.
    """

    def __init__(self, sim):
        self.sim = sim
        self.forces = DeviceForces(sim)
        m = sim.model
        self.rebuilder = DeviceRebuild(m, sim._convex)
        self.bound = DeviceStepBound(self.forces)
        # every Launcher of the loop's launches: the step's, the rebuild's, the bound's
        self.launchers = (self.forces.scratch.launch, self.rebuilder._tiles.launch,
                          self.bound._tiles.launch)  # fmt: skip
        soft = getattr(sim, "_soft_corners", None)
        self.soft = cuda.to_device(np.asarray(soft if soft is not None else np.zeros(0),
                                              np.int64))  # fmt: skip
        self._spare = None  # the list before the last rebuild, refilled by the next
        self.batch = None  # steps queued per read of the device; None: chosen (_batch)
        self._stretch = 1  # the steps between the last two rebuilds
        self._since, self._moved = 0, 0.0  # steps and displacement since the last rebuild
        # host reads of the device in the steps, steps queued, steps queued after a halt
        self.reads = self.queued = self.idle = 0
        # the host's seconds issuing the batches' launches and waiting for their reads
        self.issue_seconds = self.wait_seconds = 0.0

    # -- the call ---------------------------------------------------------------------
    def run(self, n_steps: int, record_energy: bool, sampler):
        """Advance ``n_steps`` steps (see the class), sampling the stations into
        ``sampler`` (the simulation's, or one that samples nothing); returns what
        :meth:`~labquake.solver.integration.dynamics.Simulation.run` returns."""
        sim = self.sim
        m = sim.model
        if sim.damping != "explicit":
            raise ValueError("split damping is not supported on the CUDA device")
        out = np.zeros((n_steps if record_energy else 0, 4))
        invm2 = np.repeat(m.point_invm[:, None], 2, axis=1)
        invm2[sim.point_hold] = 0.0
        rebuild_distance = sim.rebuild_distance
        d = self._upload(invm2, out, sampler)
        done = 0
        blown = False
        try:
            while done < n_steps:
                steps, moved = self._steps(d, n_steps - done, done, sim.steps, sim.time,
                                           sampler)  # fmt: skip
                done += steps
                sim.steps += steps
                sim.time += steps * sim.dt
                if sampler.full():
                    self._empty_stations(d, sampler)
                if moved != moved:  # (named below, from the state the host gets back)
                    blown = True
                    break
                if d.dropped_gap is not None and 2.0 * moved >= d.dropped_gap:
                    late = self.rebuilder.touching_dropped(self.forces.node_pos,
                                                           self.forces.vert_pos)  # fmt: skip
                    sim._report_late_drops(moved, late)
                if moved > rebuild_distance:
                    self._rebuild(d)
        finally:
            # (also when a check raises: the host then holds the state it raised at, as
            # on the CPU)
            self._download(d, sampler, record_energy, out)
        if blown:
            raise sim.non_finite_error()
        return out if record_energy else None

    def _upload(self, invm2, out, sampler):
        sim = self.sim
        m = sim.model
        f = self.forces
        f.set_loads(sim.press_seg, sim.press_p, sim.law, sim.global_damping)
        up = cuda.to_device
        d = _DeviceSteps()
        d.state = {
            "body_q": up(m.body_q), "body_v": up(m.body_v), "body_invm": up(m.body_invm),
            "point_q": up(m.point_q), "point_v": up(m.point_v),
            "point_invm": up(m.point_invm), "seg_corner": up(sim.seg_corner),
        }  # fmt: skip
        d.hist = DeviceHistory.from_host(sim.contacts)
        d.node_ptr = self.rebuilder.node_ranges(d.hist)
        d.node_damage = up(sim.node_damage)
        d.body_fcat, d.body_fcat_old = up(sim.body_fcat), up(sim.body_fcat_old)
        d.point_fcat, d.point_fcat_old = up(sim.point_fcat), up(sim.point_fcat_old)
        d.body_ftot = cuda.device_array(m.body_v.shape)
        d.point_ftot = cuda.device_array(m.point_v.shape)
        d.invm2 = up(invm2)
        d.acc = up(sim.acc)
        d.work = up(sim.work)
        d.stuck = up(np.zeros(1, np.int64))
        d.groups = [up(np.ascontiguousarray(x)) for x in (sim.group_ptr, sim.group_points,
                                                          sim.group_free)]  # fmt: skip
        d.q_ref = (up(sim.body_q_ref), up(m.body_radius), up(sim.point_q_ref), up(np.zeros(0)))
        d.servo = (up(sim.servo_points), up(sim.servo_params))
        d.servo_every = (int(sim.servo_params[SERVO_EVERY]) if sim.servo_points.shape[0] > 0
                         else 0)  # fmt: skip
        arrays = sampler.kernel_arrays()
        d.sampler = [up(x) if isinstance(x, np.ndarray) else x for x in arrays]
        d.sample_every = int(arrays[0])
        d.energy_out = up(out) if out.shape[0] else None
        n_b, n_p = m.body_q.shape[0], m.point_q.shape[0]
        d.n_b, d.n_p = n_b, n_p
        # the step's work by blocks of WORK_BLOCK rows and groups of SUM_GROUP blocks
        d.n_parts = [(n + WORK_BLOCK - 1) // WORK_BLOCK for n in (n_b, n_p)]
        d.n_groups = [(n + SUM_GROUP - 1) // SUM_GROUP for n in d.n_parts]
        n_work = sim.work.shape[0]
        d.parts = [cuda.device_array((max(n, 1), n_work)) for n in d.n_parts]
        d.group_parts = [cuda.device_array((max(n, 1), n_work)) for n in d.n_groups]
        d.absorb_part = cuda.device_array(max(d.n_parts[1], 1))
        d.absorb_group = cuda.device_array(max(d.n_groups[1], 1))
        d.n_group_rows = 2 * (sim.group_ptr.shape[0] - 1)
        # one entry per range of ROWS bodies, then of points (at least one, zero)
        d.moved = cuda.to_device(np.zeros(max(-(-n_b // ROWS) - (-n_p // ROWS), 1)))
        # the node weights as refreshed by set_loads (new contacts take theirs)
        self.rebuilder.fixed["node_weight"] = f.fixed["node_w"]
        # the lost contacts the last rebuild left out (host or device made)
        self.rebuilder.set_dropped(sim._dropped)
        d.dropped_gap = sim._drop_gap if sim._dropped else None
        d.rebuilt = False
        d.halt = cuda.device_array(3)
        return d

    def _download(self, d, sampler, record_energy, out):
        sim = self.sim
        m = sim.model
        s = d.state
        for host, dev in (
            (m.body_q, s["body_q"]), (m.body_v, s["body_v"]), (m.point_q, s["point_q"]),
            (m.point_v, s["point_v"]), (sim.body_fcat, d.body_fcat),
            (sim.body_fcat_old, d.body_fcat_old), (sim.point_fcat, d.point_fcat),
            (sim.point_fcat_old, d.point_fcat_old), (sim.acc, d.acc), (sim.work, d.work),
            (sim.seg_corner, s["seg_corner"]), (sim.body_q_ref, d.q_ref[0]),
            (sim.point_q_ref, d.q_ref[2]), (sim.node_damage, d.node_damage),
        ):  # fmt: skip
            host[...] = dev.copy_to_host()
        if record_energy:
            out[...] = d.energy_out.copy_to_host()
        arrays = sampler.kernel_arrays()
        for i in (_UPPER_J, *range(14, 22)):  # the walks' starts and the station buffers
            arrays[i][...] = d.sampler[i].copy_to_host()
        f = self.forces
        sim.vert_pos[...] = f.vert_pos.copy_to_host()
        sim.vert_vel[...] = f.vert_vel.copy_to_host()
        sim.vert_invm[...] = f.vert_invm.copy_to_host()
        sim.node_pos[...] = f.node_pos.copy_to_host()
        sim.node_vel[...] = f.node_vel.copy_to_host()
        sim.node_invm[...] = f.node_invm.copy_to_host()
        sim.contacts = d.hist.to_host()
        sim._spare_contacts = None
        sim._dropped = self.rebuilder.dropped_host()
        if d.rebuilt:  # (the last rebuild's report with its dropped contacts, as the CPU's)
            sim.last_report.dropped = sim._dropped
        sim.stuck_walks += int(d.stuck.copy_to_host()[0])

    def _empty_stations(self, d, sampler):
        """The full station buffers to the host, emptied there by the sampler's
        ``on_full``, the emptied count back to the device."""
        arrays = sampler.kernel_arrays()
        for i in range(14, 22):
            arrays[i][...] = d.sampler[i].copy_to_host()
        sampler.on_full()
        check_emptied(sampler)
        d.sampler[_BUF_COUNT].copy_to_device(arrays[_BUF_COUNT])

    # -- the steps between two rebuilds ---------------------------------------------------
    def _steps(self, d, n_steps, out_row, step0, time0, sampler):
        """Steps until ``n_steps`` are done, a body or point has moved more than the
        rebuild distance, or the station buffers are full; returns the steps done and the
        largest displacement since the last rebuild.

        The steps are queued in batches (:meth:`_batch`) and the device is read once per
        batch: each step ends with :func:`_check_moved`, which halts the stretch at the
        step that moved past the rebuild distance, so the steps queued after it change
        nothing (:func:`~labquake.solver.contact._cuda_kernels.running`), and the host
        then takes its own count of the steps, samples and force buffers back to it."""
        sim = self.sim
        f = self.forces
        state = d.state
        dt = sim.dt
        n_b, n_p = d.n_b, d.n_p
        half = 0.5 * dt
        rebuild_distance = sim.rebuild_distance
        contacts = d.hist.kernel_arrays()
        n_contacts = d.hist.n
        capacity = sampler.capacity if hasattr(sampler, "capacity") else 0
        k_sample = int(sampler.kernel_arrays()[_BUF_COUNT][0])
        n_energy = d.energy_out.shape[0] if d.energy_out is not None else 0
        halt = d.halt
        L = f.scratch.launch
        L(_reset_halt, 1, 1, halt)  # (a launch, not a copy: the host does not wait for it)
        n_moved = d.moved.shape[0]
        k_after = []  # the sample count after each queued step
        done_steps = n_steps
        moved = 0.0
        step = 0
        since = self._since  # steps since the last rebuild, at the stretch's start
        batch_end = self._batch(since, self._moved, n_steps)
        issued = time.perf_counter()  # (the batch's first launch)
        while step < n_steps:
            if step == 0:  # each stretch starts, as the CPU's run_steps, with a first kick
                L(_first_kick, _blocks(n_b), THREADS, halt, d.body_fcat, state["body_invm"],
                                                   state["body_v"], half, n_b)  # fmt: skip
                L(_first_kick, _blocks(n_p), THREADS, halt, d.point_fcat, d.invm2,
                                                   state["point_v"], half, n_p)  # fmt: skip
            else:
                L(_kick_total, _blocks(_ranges(n_b) + _ranges(n_p)), THREADS,
                    halt, d.body_ftot, state["body_invm"], state["body_v"], half, n_b,
                    d.point_ftot, d.invm2, state["point_v"], n_p,
                )  # fmt: skip
            if d.n_group_rows:
                L(_rigid_groups, d.n_group_rows, RIGID_THREADS,
                    halt, *d.groups, state["point_v"], state["point_invm"])  # fmt: skip
            d.body_fcat, d.body_fcat_old = d.body_fcat_old, d.body_fcat
            d.point_fcat, d.point_fcat_old = d.point_fcat_old, d.point_fcat
            L(_drift, _blocks(_ranges(n_b) + _ranges(n_p)), THREADS,
                halt, state["body_q"], state["body_v"], dt, n_b, state["point_q"],
                state["point_v"], n_p,
            )  # fmt: skip
            row = out_row + step
            want_energy = step == n_steps - 1 or row < n_energy
            f.forces(state, contacts, n_contacts, d.node_ptr, d.body_fcat, d.point_fcat, d.acc,
                     want_energy, d.stuck, halt)  # fmt: skip
            if d.n_parts[1]:  # (SUM_GROUP threads a block: a group of blocks each)
                L(_absorb_blocks, d.n_groups[1], SUM_GROUP,
                    halt, d.point_fcat, d.point_fcat_old, f.fixed["point_vref"],
                    f.fixed["point_vref_src"], state["point_v"], dt, n_p, d.absorb_part,
                    d.absorb_group,
                )  # fmt: skip
            L(_work_and_kick_blocks, max(d.n_groups[0] + d.n_groups[1], 1), SUM_GROUP,
                halt, d.body_fcat, d.body_fcat_old, state["body_invm"], state["body_v"],
                d.parts[0], d.group_parts[0], d.body_ftot, n_b, d.point_fcat,
                d.point_fcat_old, d.invm2, state["point_v"], d.parts[1], d.group_parts[1],
                d.point_ftot, n_p, dt, half,
            )  # fmt: skip
            L(_close_step, 1 + d.n_group_rows, RIGID_THREADS,
                halt, d.absorb_group, d.n_groups[1], d.acc, d.group_parts[0], d.n_groups[0],
                d.group_parts[1], d.n_groups[1], d.work, *d.groups, state["point_v"],
                state["point_invm"],
            )  # fmt: skip
            if row < n_energy:
                # (a row of its own each step: numba's launch, not a kept one)
                _energy_row[1, 1](halt, state["body_v"], state["body_invm"], state["point_v"],
                                  state["point_invm"], d.acc, d.energy_out[row])  # fmt: skip
            done = step0 + step + 1
            if d.servo_every > 0 and done % d.servo_every == 0:
                L(_servo, 1, RIGID_THREADS, halt, d.point_fcat, state["point_v"],
                                         state["point_invm"], *d.servo, d.work)  # fmt: skip
            full = False
            if d.sample_every > 0 and done % d.sample_every == 0:
                self._sample(d, k_sample, time0 + (step + 1) * dt)
                k_sample += 1
                full = k_sample == capacity
            L(_displacement, _blocks(n_moved), THREADS,
                state["body_q"], d.q_ref[0], d.q_ref[1], state["point_q"], d.q_ref[2],
                d.q_ref[3], n_b, n_p, d.moved,
            )  # fmt: skip
            L(_check_moved, 1, THREADS, halt, d.moved, n_moved, rebuild_distance, step + 1)
            k_after.append(k_sample)
            step += 1
            self.queued += 1
            if not (full or step == batch_end or step == n_steps):
                continue
            read = time.perf_counter()
            h = halt.copy_to_host()  # (waits for the batch: the host's one read of it)
            self.reads += 1
            self.issue_seconds += read - issued
            issued = time.perf_counter()
            self.wait_seconds += issued - read
            moved = float(h[2])
            if h[0] != 0.0:  # the step that moved past the rebuild distance
                done_steps = int(h[1])
                self.idle += step - done_steps
                if (step - done_steps) % 2:  # the force buffers as that step left them
                    d.body_fcat, d.body_fcat_old = d.body_fcat_old, d.body_fcat
                    d.point_fcat, d.point_fcat_old = d.point_fcat_old, d.point_fcat
                k_sample = k_after[done_steps - 1]
                self._stretch = since + done_steps
                break
            if full:
                done_steps = step
                break
            batch_end = step + self._batch(since + step, moved, n_steps - step)
        self._since = since + done_steps
        self._moved = moved
        # the sampler's host count follows the device's (full(): the buffers come back)
        sampler.kernel_arrays()[_BUF_COUNT][0] = k_sample
        return done_steps, moved

    def _batch(self, done: int, moved: float, left: int) -> int:
        """How many steps to queue before the next read of the device, ``done`` steps
        after the last rebuild, with the largest displacement since then ``moved``.

        A read costs a wait for the device; a step queued past the rebuild is launched for
        nothing.  The first batch of a stretch is nine tenths of the last stretch that
        ended in a rebuild; later ones are the steps a displacement growing as the square
        of time would take to the rebuild distance (fewer than a steady drift would:
        the estimate errs toward another read).  :attr:`batch`, where set, fixes it."""
        if self.batch is not None:
            k = int(self.batch)
        elif done == 0:
            k = int(0.9 * self._stretch)
        elif moved > 0.0:
            ratio = self.sim.rebuild_distance / moved
            k = int(done * (np.sqrt(ratio) - 1.0)) if ratio > 1.0 else 1
        else:  # nothing has moved yet
            k = MAX_BATCH
        return max(1, min(k, MAX_BATCH, left))

    def _sample(self, d, k, time):
        """One station sample into row ``k``: the frame, the stations one thread each, the
        friction's sums (the CPU's ``sample_stations``, the same bits)."""
        f = self.forces
        x = d.sampler
        (ref_q, origin, lower_a, lower_b, lower_xi, lower_chain, upper_chain, upper_j,
         adj_ptr, adj_tri, adj_w, weights) = x[1:13]  # fmt: skip
        n = lower_a.shape[0]
        L = f.scratch.launch
        frame = f.scratch.get("sample_frame", 6)
        terms = f.scratch.get("sample_terms", max(n, 1), (2,))
        L(_sample_frame, 1, RIGID_THREADS, d.state["point_q"], origin, lower_chain, upper_chain,
                                        frame)  # fmt: skip
        # (the buffers' rows of this sample: numba's launch, not a kept one)
        _sample_each[_blocks(n), THREADS](
            d.halt, d.state["point_q"], d.state["point_v"], ref_q, origin, lower_a, lower_b,
            lower_xi, upper_chain, upper_j, adj_ptr, adj_tri, adj_w, f.fixed["tri"],
            f.fixed["tri_dndx"], f.fixed["tri_lam"], f.fixed["tri_mu"],
            bool(self.sim.model.corotational), x[14][k], x[15][k], x[16][k], x[17][k], x[13],
            frame, n, terms,
        )  # fmt: skip
        L(_sample_close, 1, RIGID_THREADS, d.halt, weights, terms, n, frame, k, time, *x[18:22])

    # -- the rebuild ------------------------------------------------------------------
    def _rebuild(self, d):
        """The CPU's ``Simulation._rebuild`` and time-step check, on the device."""
        sim = self.sim
        f = self.forces
        s = d.state
        f.update_points(s)
        n_soft = self.soft.shape[0]
        if n_soft:
            _renew_corners[_blocks(n_soft), THREADS](
                f.vert_pos, f.fixed["vert_point"], f.fixed["seg_a"], f.fixed["seg_b"],
                f.fixed["seg_next"], f.fixed["seg_prev"], self.soft, n_soft, s["seg_corner"],
            )  # fmt: skip
        self.rebuilder.bond_damage(d.hist, d.node_ptr, d.node_damage)
        drop_gap = sim.lost_drop * sim.rebuild_distance if sim.lost_drop else None
        old = d.hist
        d.hist, report = self.rebuilder.rebuild(
            old, f.node_pos, f.vert_pos, sim.margin, sim.czm.delta_lim,
            cohesive_share=sim.cohesive_share, drop_gap=drop_gap,
            spare=self._spare,
        )  # fmt: skip
        self._spare = old
        d.node_ptr = self.rebuilder.node_ranges(d.hist, d.node_ptr)
        sim._drop_gap = drop_gap
        d.dropped_gap = drop_gap if report["dropped_lost"] else None
        sim.dropped_lost += report["dropped_lost"]
        sim.retained_live += report["retained"]
        sim.dropped_live += report["dropped_live"]
        sim.rebuilds += 1
        d.rebuilt = True
        self._since, self._moved = 0, 0.0
        _copy(d.q_ref[0], s["body_q"])
        _copy(d.q_ref[2], s["point_q"])
        sim.last_report = RebuildReport(
            found=report["found"], new=report["new"], retained=report["retained"],
            reallocations=0, dropped_lost=report["dropped_lost"],
        )  # fmt: skip
        self._check_time_step(d)

    def _check_time_step(self, d):
        """:meth:`~labquake.solver.integration.dynamics.Simulation.check_time_step` of the
        new list at the current positions, its Gershgorin bound on the device
        (:class:`~labquake.solver.integration._cuda_time_step.DeviceStepBound`); only where
        the step then needs the eigenvalue bound again (after ``use_eigen_step_bound``,
        contacts formed since) do the list and the positions come to the host."""
        sim = self.sim
        gershgorin = self.bound.gershgorin(d.state, d.hist, self.forces.fixed["law"])
        if sim.step_ratio > 1.0 and sim.dt > sim.step_ratio * gershgorin:
            m = sim.model
            f = self.forces
            s = d.state
            m.body_q[...] = s["body_q"].copy_to_host()
            m.point_q[...] = s["point_q"].copy_to_host()
            sim.vert_pos[...] = f.vert_pos.copy_to_host()
            sim.vert_invm[...] = f.vert_invm.copy_to_host()
            sim.node_pos[...] = f.node_pos.copy_to_host()
            sim.node_invm[...] = f.node_invm.copy_to_host()
            sim.contacts = d.hist.to_host()
        sim.check_time_step(sim.dt, _points_current=True, _gershgorin=gershgorin)


# positions in the sampler's kernel_arrays: each station's walk start on the upper chain
# (updated by every sample), the count of the station buffers (14-20)
_UPPER_J = 8
_BUF_COUNT = 21
MAX_BATCH = 64  # the most steps queued before the host reads the device
