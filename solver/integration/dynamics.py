"""Explicit dynamics of grains, plates and membranes: time loop, stability, energy accounting.

Physics reference: Section II of the seed paper (explicit solver of MELODY) and the
"Stability" section of docs/physics.md.  Velocity Verlet (second order,
symplectic without damping) on (x, y, θ) of every body; contact damping γ; optional global
(mass-proportional) damping for quasi-static stages.

Energy balance, all per unit width [J/m]:

.. math::

    K + E_{el} + W_{damp} + W_{damage} + W_{friction} = K_0 + E_{el,0} + W_{ext},

with :math:`E_{el}` the energy stored in the contacts and in the membrane strips,
:math:`W_{damage}` the work done on the cohesive bonds (integrated in gap space) minus
their stored energy, :math:`W_{friction}` the same for the frictional plate and membrane
contacts, and :math:`W_{ext}` the work of the plates and of the confining pressure (on the
grain skin or on the membranes' outer faces).  Body-side and
gap-side work are computed independently, so the closing of the balance checks the
kinematics of the contacts, not only the integrator.
"""

from __future__ import annotations

import os
import warnings

import numpy as np

from ..contact._kernels import (
    ACC_ELASTIC,
    ACC_FEM,
    ACC_N,
    ACC_STRIP,
    LAW_BLOCK,
    LAW_CZM,
    LAW_MEMBRANE,
    LAW_TIE,
    LAW_WALL,
    N_LAWS,
    convex_rigid_bodies,
    separation_bound,
)
from ..contact._kernels_parallel import REC_ROWS, chunk_plan
from ..contact.czm import CZMParams
from ..contact.history import ContactHistory, count_missing, live_contacts, rebuild_contacts
from ..continuum._kernels import fem_row_sums
from . import _dynamics_kernels as K
from ._station_kernels import check_emptied

__all__ = ["Simulation", "TimeStepError"]


class TimeStepError(ValueError):
    """A time step above the critical step of the current contacts was requested."""


class NonFiniteState(RuntimeError):
    """A body's or a point's position is no longer finite: the run blew up."""


# contacts from which the contact kernel runs on numba's threads by default (about 3000
# grains; see Simulation._contact_threads)
PARALLEL_MIN_CONTACTS = 50_000

# lost cohesive contacts farther from their convex partner than this many rebuild distances
# leave the list at a rebuild (Simulation.lost_drop): every point moves less than one
# rebuild distance before the next rebuild (up to the last step's overshoot, checked), so
# the pair closes by less than two of them and cannot touch; 12 % of the contacts of a
# bonded 1e4-grain assembly and 11 % of the sawcut-S45's after its first steps
LOST_DROP = 2.2


def _corners_to_renew(model) -> np.ndarray:
    """The segments whose corner bounds a rebuild renews: those whose own vertices or
    whose neighbours' vertices are not all of one rigid body (a deformable vertex, or a
    segment joining two bodies)."""
    m = model
    body = np.where(m.vert_point >= 0, -1, m.vert_body)  # -1: a deformable vertex
    owner = np.where(body[m.seg_a] == body[m.seg_b], body[m.seg_a], -1)  # -1: none rigid
    renew = owner < 0
    for nb in (m.seg_next, m.seg_prev):
        has = nb >= 0
        renew |= has & (owner[np.maximum(nb, 0)] != owner)
    return np.flatnonzero(renew)


def thread_safe_model(model) -> bool:
    """Whether the threaded contact kernel, scatter and gather can run on ``model`` with
    the serial bits and without races: nodes and vertices numbered body after body; every
    node on a segment of its own body; every vertex in the segments of one body only, and
    each segment's neighbours in its body (a contact's walk then stays on its partner body,
    whose vertices only it writes); every deformable point moved by one body's vertices.
    All the model builders give this; checked once per simulation, not assumed."""
    m = model
    seg_body = m.seg_body
    ok = bool((np.diff(m.node_body) >= 0).all() and (np.diff(m.vert_body) >= 0).all())
    ok = ok and bool((seg_body[m.node_seg] == m.node_body).all())
    for nb in (m.seg_next, m.seg_prev):
        has = nb >= 0
        ok = ok and bool((seg_body[nb[has]] == seg_body[has]).all())

    def one_owner(key, owner):  # every key (>= 0) goes with one owner only
        keep = key >= 0
        pairs = np.unique(np.stack([key[keep], owner[keep]]), axis=1)
        return bool(np.unique(pairs[0]).size == pairs.shape[1])

    ends = np.concatenate([m.seg_a, m.seg_b])
    ok = ok and one_owner(ends, np.concatenate([seg_body, seg_body]))
    return ok and one_owner(m.vert_point, m.vert_body)


DAMPING_SCHEMES = ("explicit", "split")  # Simulation(damping=...)
DEVICES = ("cpu", "cuda")  # Simulation.device
# Simulation(czm_weighting=...): the share of the law each side of a grain–grain interface
# applies on its node's tributary length
CZM_WEIGHTINGS = {"per_side": 1.0, "shared": 0.5}


class Simulation:
    """Time integration of a :class:`~labquake.solver.model.Model`.

    Parameters
    ----------
    model : Model
        Bodies, deformable points and geometry (modified in place as the run advances).
    czm : CZMParams
        Grain–grain contact law.
    czm_weighting : {"per_side", "shared"}
        How the two sides of a grain–grain interface apply it (each contact is a node of
        one grain on a segment of the other, and every interface is seen from both
        sides).  ``"per_side"`` (the default): each side applies the whole law on its
        node's tributary length, as a code treating contacts per body does, so that the
        interface is twice as stiff and as strong as the law; this is the weighting that
        reproduces the paper's calibration (docs/solver.md, "Calibration").  ``"shared"``:
        the sides share it at half weight, so that the interface is the law.  Also an
        attribute (read at each rebuild; it applies to the contacts formed after it).
    dt : float
        Time step [s]; refused (:class:`TimeStepError`) above the critical step.
    margin : float, optional
        Verlet margin [m] (default: max(0.1 d, 1.5 δ_loss)); must exceed δ_loss so that a
        contact leaves the list only once lost.
    wall_stiffness, wall_friction, wall_gamma : float
        Plate contacts: penalty stiffness [Pa/m] (default the CZM k), Coulomb friction and
        damping ratio (default the CZM γ).
    membrane_stiffness, membrane_friction, membrane_gamma : float
        Membrane–grain contacts (two-sided, like grain pairs): penalty stiffness of the
        interface [Pa/m] (default the CZM k), Coulomb friction, damping ratio.
    tie_stiffness, tie_gamma : float
        Tie between the grain layer and its continuum (unbreakable, linear): penalty
        stiffness of the interface [Pa/m] (default the CZM k) and damping ratio (default
        the CZM γ).
    block_stiffness, block_friction, block_gamma : float
        Frictional contact between two continua (sample and loading block): penalty
        stiffness [Pa/m] (default the CZM k), Coulomb friction, damping ratio (default γ).
    global_damping : float
        Mass-proportional damping rate [1/s] (0: none), on bodies and points.
    damping : {"explicit", "split"}
        How the contact dashpots are integrated (also an attribute, set before a run).
        ``"explicit"`` (the default): as forces at the half-step velocity, inside the
        velocity-Verlet step; they then bound the stable step with the springs
        (:meth:`critical_time_step`).  ``"split"``: each dashpot integrated exactly over
        the step, contact after contact, after the Verlet step
        (:func:`~labquake.solver.integration._damping_kernels.damp_contacts`): stable at any
        step, so
        that only the springs, the finite elements and their Rayleigh damping bound it
        (on the demo 3.5 ns instead of 1.9 ns).  Experimental: the splitting lets the
        heavily overdamped grain modes creep too fast ((x/2) coth(x/2) times their
        terminal velocity, x = c a h: about x/2 for x >> 1), and at 0.8 of its bound
        the demo's catalogue differs beyond its run-to-run spread (docs/solver.md,
        "Split damping"); no scene uses it by default.
    capacity : int, optional
        Initial contact capacity (default: what the first contact list needs; grows as
        needed).
    lost_drop : float or None
        At each rebuild (the first list included), the lost cohesive contacts (broken
        bonds, pairs never bonded) whose node is farther than ``lost_drop`` rebuild
        distances (:attr:`rebuild_distance`) from a convex rigid partner leave the list
        (:func:`~labquake.solver.contact.history.rebuild_contacts`, ``drop_gap``); one that
        touches again later comes back fresh, as one out of the broad phase's reach does
        (default ``LOST_DROP``, 2.2; None keeps them; also an attribute, read at each
        rebuild and saved in checkpoints).  They carry no force, so the forces are
        unchanged, up to round-off once such a contact touches again: it comes back with
        its tangential gap counted from 0, not from its old value.  The step saves their
        update (12 % of the contacts of a bonded 1e4-grain assembly).  Only the last step
        before a rebuild can take a point past the rebuild distance (by one step's motion,
        11 % of it in the demo's first steps): when a point has moved half the gap or
        more, the left-out contacts are bounded again at the current positions, and any
        that may touch is counted in ``drop_overshoots``, with a warning; the rebuild
        finds it again, and it acts one step late (it misses the force of the step it
        touched in: half a kick at the end of that step, half at the start of the next;
        tested).  Re-evaluating the forces after the rebuild would save half of that but
        take every contact's damping at the full-step velocity once.
    """

    def __init__(
        self,
        model,
        czm: CZMParams,
        dt: float,
        *,
        czm_weighting: str = "per_side",
        margin: float | None = None,
        wall_stiffness: float | None = None,
        wall_friction: float = 0.3,
        wall_gamma: float | None = None,
        membrane_stiffness: float | None = None,
        membrane_friction: float = 0.3,
        membrane_gamma: float | None = None,
        tie_stiffness: float | None = None,
        tie_gamma: float | None = None,
        block_stiffness: float | None = None,
        block_friction: float = 0.3,
        block_gamma: float | None = None,
        global_damping: float = 0.0,
        damping: str = "explicit",
        capacity: int | None = None,
        bond: bool = True,
        lost_drop: float | None = LOST_DROP,
    ):
        self.model = model
        self.czm = czm
        if czm_weighting not in CZM_WEIGHTINGS:
            raise ValueError(f"czm_weighting is {czm_weighting!r}; expected one of "
                             f"{tuple(CZM_WEIGHTINGS)}")  # fmt: skip
        self.czm_weighting = czm_weighting
        self.lost_drop = lost_drop
        self.dropped_lost = 0  # lost contacts left out by the rebuilds (lost_drop)
        self.drop_overshoots = 0  # left-out contacts that may have touched a step late
        self._drop_gap = None  # the gap past which the last rebuild left them out [m]
        self._dropped = ()  # their nodes, segments and shifts
        d = model.grain_size
        self.margin = max(0.1 * d, 1.5 * czm.delta_loss) if margin is None else float(margin)
        if self.margin <= czm.delta_loss:
            raise ValueError(
                f"margin is {self.margin!r} m; expected > delta_loss = {czm.delta_loss!r} m "
                "(a live contact must never leave the Verlet list)"
            )
        self.law = np.zeros((N_LAWS, 8))
        self.law[LAW_CZM, :7] = [czm.k, czm.p_lim, czm.p_res, czm.delta_lim, czm.delta_res,
                                 czm.delta_loss, czm.gamma]  # fmt: skip
        for row, k, mu, g in (
            (LAW_WALL, wall_stiffness, wall_friction, wall_gamma),
            (LAW_MEMBRANE, membrane_stiffness, membrane_friction, membrane_gamma),
            (LAW_TIE, tie_stiffness, 0.0, tie_gamma),
            (LAW_BLOCK, block_stiffness, block_friction, block_gamma),
        ):
            self.law[row, :3] = [czm.k if k is None else float(k), mu,
                                 czm.gamma if g is None else float(g)]  # fmt: skip
        self.global_damping = float(global_damping)
        self.damping = damping
        self.step_ratio = 1.0  # eigenvalue / Gershgorin step bound (use_eigen_step_bound)
        nb = model.n_bodies
        npt = model.n_points
        self.vert_pos = model.vertex_positions()
        self.vert_vel = np.zeros_like(self.vert_pos)
        self.vert_invm = np.zeros(self.vert_pos.shape[0])
        self.node_pos = model.node_positions()
        self.node_vel = np.zeros_like(self.node_pos)
        self.node_invm = np.zeros(self.node_pos.shape[0])
        # the own segment's vertices of every node, resolved once (no per-step indirection)
        self.node_va = np.ascontiguousarray(model.seg_a[model.node_seg])
        self.node_vb = np.ascontiguousarray(model.seg_b[model.node_seg])
        self.node_f = np.zeros((self.node_pos.shape[0], 4))
        self.vert_f = np.zeros((self.vert_pos.shape[0], 4))
        self.body_fcat = np.zeros((nb, K.N_CAT, 3))
        self.body_fcat_old = np.zeros_like(self.body_fcat)
        self.point_fcat = np.zeros((npt, K.N_CAT, 2))
        self.point_fcat_old = np.zeros_like(self.point_fcat)
        self.acc = np.zeros(ACC_N)
        self.work = np.zeros(K.W_N)
        self.press_seg = np.zeros(0, np.int64)
        self.press_p = np.zeros(0)
        # directions of points whose velocity is prescribed (rollers, plates): they keep
        # their current velocity whatever the forces
        self.point_hold = np.zeros((npt, 2), bool)
        # rigid groups of points (plates): CSR lists and the directions they move as one
        self.groups = []
        self._group_arrays()
        # inside the time loop: a servo on some held points' y velocity (set_servo) and a
        # station sampler (labquake.solver.output.stations.StationSampler); none by default
        self.parallel_contacts = None  # None: by size and thread count (_contact_threads)
        self._thread_safe = None  # thread_safe_model(model), once the threads are wanted
        self._owner_cuts = {}  # thread count -> (node, vertex) ranges of the threaded passes
        self._chunk_plans = {}  # thread count -> chunk_plan of the current contacts
        self.servo_points = np.zeros(0, np.int64)
        self.servo_params = np.zeros(4)
        self._device = "cpu"
        self._stepper = None
        self.sampler = None
        self.time = 0.0
        self.steps = 0
        self.rebuilds = 0
        self.retained_live = 0
        self.dropped_live = 0
        self.stuck_walks = 0
        self.contacts = ContactHistory.empty(capacity or 1)
        # the history before the last rebuild, refilled by the next: a ContactHistory taken
        # from sim.contacts is valid until the rebuild after next (copy what must last)
        self._spare_contacts = None
        self._broad_scratch = []  # the broad phase's output arrays, kept between rebuilds
        # bond state per contact node, kept here because a contact leaves the list once
        # lost (and comes back fresh if it touches again): which nodes started bonded, and
        # the largest damage their bond reached
        n_nodes = self.node_pos.shape[0]
        self.node_damage = np.zeros(n_nodes)
        # the rigid bodies whose contour is a convex polygon (their shape does not change)
        self._convex = convex_rigid_bodies(self.vert_pos, model.vert_point, model.seg_a,
                                           model.seg_b, model.seg_next, model.seg_body,
                                           model.n_bodies)  # fmt: skip
        self._rebuild(initial=bond)
        c = self.contacts
        self.node_bonded = np.zeros(n_nodes, bool)
        self.node_bonded[c.node[: c.n][c.bonded[: c.n] == 1]] = True
        self.initial_bonds = int(self.node_bonded.sum())
        self.dt = float(dt)
        self.check_time_step(self.dt)
        self._forces()
        self.initial_energy = self.kinetic_energy() + self.elastic_energy()

    # -- where the time loop runs ---------------------------------------------------------
    @property
    def device(self) -> str:
        """Where :meth:`run` advances the steps: ``"cpu"`` (numba's CPU kernels, the
        default) or ``"cuda"`` (the same updates on a CUDA device,
        :class:`~labquake.solver.integration._cuda_kernels.DeviceStepper`; numba-cuda, or
        numba's CUDA simulator): the steps, the contact rebuilds and their step checks,
        with the state on the device for the whole call.  Split damping is not supported
        there."""
        return self._device

    @device.setter
    def device(self, value: str) -> None:
        if value not in DEVICES:
            raise ValueError(
                f"device is {value!r}; expected one of {', '.join(map(repr, DEVICES))}"
            )
        if value == "cuda":
            if self._damping != "explicit":
                raise ValueError(
                    "device 'cuda' needs damping 'explicit'; this simulation's is "
                    f"{self._damping!r}"
                )
            from numba import cuda

            if not (cuda.is_available() or os.environ.get("NUMBA_ENABLE_CUDASIM") == "1"):
                raise ValueError(
                    "device is 'cuda' but numba finds no CUDA device (install labquake[gpu] "
                    "on a machine with an NVIDIA GPU, or set NUMBA_ENABLE_CUDASIM=1 for "
                    "numba's CUDA simulator)"
                )
        self._device = value
        self._stepper = None

    # -- damping scheme -------------------------------------------------------------------
    @property
    def damping(self) -> str:
        """How the contact dashpots are integrated: ``"explicit"`` or ``"split"`` (see the
        class's parameters)."""
        return self._damping

    @damping.setter
    def damping(self, value: str) -> None:
        if value not in DAMPING_SCHEMES:
            raise ValueError(
                f"damping is {value!r}; expected one of {', '.join(map(repr, DAMPING_SCHEMES))}"
            )
        if value != "explicit" and getattr(self, "_device", "cpu") == "cuda":
            raise ValueError(f"damping is {value!r}; the device 'cuda' supports 'explicit' only")
        changed = value != getattr(self, "_damping", value)
        self._damping = value
        if changed:
            self.step_ratio = 1.0  # (an eigenvalue bound measured for the other scheme)
            # the stored forces are the next step's first kick: with or without dashpots
            self._forces()

    def _damping_arrays(self):
        """The contact kernel's ``c_damp``: empty for explicit damping, else one row of 8
        per contact of the capacity (kept between steps; it holds no state)."""
        if self._damping == "explicit":
            return _NO_DAMP
        cap = self.contacts.capacity
        if getattr(self, "_c_damp", None) is None or self._c_damp.shape[0] < cap:
            # the kernel's 4 columns (c_n, c_t, n_x, n_y), then the pass's 4 (impulse
            # factors and inverse effective masses, damp_contacts)
            self._c_damp = np.zeros((cap, 8))
        return self._c_damp

    def _bound_law(self):
        """The law table the step bounds see: with split damping the contact dashpots are
        stable at any step, so their damping ratios are left out."""
        if self._damping == "explicit":
            return self.law
        return self._law_without_dashpots()

    def _law_without_dashpots(self):
        """A copy of the law table with every damping ratio 0 (the CZM's γ in its column 6,
        the other laws' in column 2)."""
        law = self.law.copy()
        law[LAW_CZM, 6] = 0.0
        law[np.arange(law.shape[0]) != LAW_CZM, 2] = 0.0
        return law

    def _group_damping(self):
        """What the split dashpots need besides the contacts: each point's rigid group (-1:
        none), each group's inverse mass in its free directions (0 in held ones), each
        node's body and whether each body is rigid (no vertex on a point); made once, and
        again when the groups or held directions change (:meth:`_group_arrays`)."""
        if getattr(self, "_split_arrays", None) is None:
            self._split_arrays = self._make_group_damping()
        return self._split_arrays

    def _make_group_damping(self):
        m = self.model
        point_group = np.full(m.n_points, -1, np.int64)
        group_invm = np.zeros((len(self.groups), 2))
        for g, pts in enumerate(self.groups):
            point_group[pts] = g
            mass = float(np.sum(1.0 / m.point_invm[pts]))
            group_invm[g] = np.where(self.group_free[g], 1.0 / mass, 0.0)
        body_rigid = np.ones(m.n_bodies, np.bool_)
        body_rigid[m.vert_body[m.vert_point >= 0]] = False
        return point_group, group_invm, np.ascontiguousarray(m.node_body), body_rigid

    # -- contacts -------------------------------------------------------------------------
    @property
    def contacts(self) -> ContactHistory:
        """The current contact list (replaced, never edited in place, by a rebuild or a
        restart: the threaded kernel's chunk plans are kept for it until then)."""
        return self._contacts

    @contacts.setter
    def contacts(self, history: ContactHistory) -> None:
        self._contacts = history
        self._chunk_plans = {}

    def _update_points(self):
        m = self.model
        K.update_vertices(
            m.body_q, m.body_v, m.body_invm, m.vert_body, m.vert_local, m.vert_point,
            m.point_q, m.point_v, m.point_invm, self.vert_pos, self.vert_vel, self.vert_invm, 0,
        )  # fmt: skip
        K.update_nodes(
            self.node_va, self.node_vb, m.node_xi, self.vert_pos, self.vert_vel,
            self.vert_invm, self.node_pos, self.node_vel, self.node_invm, 0,
        )  # fmt: skip

    def _corner_bounds(self):
        """tan(φ/2) of the turn at each segment's start and end corner, (n_segments, 2), for
        the narrow phase's guard (see ``_walk``): a convex corner's value with a margin
        (round-off for rigid owners; 0.05 rad for deformable segments, whose corners turn
        as they strain between rebuilds), inf at a reflex corner, 0 at an open end
        (:func:`~labquake.solver.integration._dynamics_kernels.corner_bounds`)."""
        m = self.model
        corner = getattr(self, "seg_corner", None)
        soft = getattr(self, "_soft_corners", None)
        if corner is None or soft is None or corner.shape != (m.seg_a.shape[0], 2):
            corner = K.corner_bounds(self.vert_pos, m.vert_point, m.seg_a, m.seg_b, m.seg_next,
                                     m.seg_prev)  # fmt: skip
            # later rebuilds renew only the corners whose vertices are not all of one rigid
            # body: a rigid polygon's turns do not change as it moves (up to round-off,
            # which the rigid corners' margin covers ten thousand times over), and
            # renewing all of them was a tenth of a rebuild at the S45
            self._soft_corners = _corners_to_renew(m)
            return corner
        # a new array, not the old one edited: whoever holds the last bounds keeps them
        corner = corner.copy()
        K.update_corner_bounds(self.vert_pos, m.vert_point, m.seg_a, m.seg_b, m.seg_next,
                               m.seg_prev, soft, corner)  # fmt: skip
        return corner

    def _rebuild(self, initial: bool = False):
        m = self.model
        self._update_points()
        self.seg_corner = self._corner_bounds()
        self.bond_damage()  # before lost contacts leave the list
        old = self.contacts
        live_keys = old.keys(m.n_bodies)[live_contacts(old)]
        drop_gap = self.lost_drop * self.rebuild_distance if self.lost_drop else None
        self.contacts, report = rebuild_contacts(
            old, m, self.node_pos, self.vert_pos, self.margin, self.czm.delta_lim,
            initial=initial, spare=self._spare_contacts, n_jobs=self._threads(),
            scratch=self._broad_scratch, drop_gap=drop_gap, convex=self._convex,
            cohesive_share=self.cohesive_share,
        )  # fmt: skip
        self._drop_gap = drop_gap
        self._dropped = report.dropped
        self.dropped_lost += report.dropped_lost
        self._spare_contacts = old if old is not self.contacts else None
        self.retained_live += report.retained
        # invariant: a live contact is never dropped (checked, not assumed)
        self.dropped_live += count_missing(live_keys, self.contacts.keys(m.n_bodies))
        self.rebuilds += 1
        self.body_q_ref = m.body_q.copy()
        self.point_q_ref = m.point_q.copy()
        self.last_report = report

    @property
    def cohesive_share(self) -> float:
        """The share of the cohesive law each side of a grain–grain interface applies on its
        node's tributary length (1: ``czm_weighting = "per_side"``, 0.5: ``"shared"``)."""
        return CZM_WEIGHTINGS[self.czm_weighting]

    @property
    def lost_drop(self) -> float | None:
        """Rebuild distances beyond which lost contacts leave the list (None: kept)."""
        return self._lost_drop

    @lost_drop.setter
    def lost_drop(self, value) -> None:
        if value is not None and not float(value) >= 2.0:
            raise ValueError(
                f"lost_drop is {value!r}; expected None or at least 2 rebuild distances "
                "(a pair closes by up to two of them before the next rebuild)"
            )
        self._lost_drop = None if value is None else float(value)

    @property
    def rebuild_distance(self) -> float:
        """Displacement of any point since the last rebuild that triggers the next [m]:
        half of what the margin leaves beyond δ_loss, so that a pair closes by less than
        the margin before a live contact could leave the list."""
        return 0.5 * (self.margin - self.czm.delta_loss)

    def bond_damage(self) -> np.ndarray:
        """Largest damage reached by the bond of every contact node, shape (n_nodes,) [1]
        (0 for nodes that did not start bonded; see ``node_bonded``)."""
        c = self.contacts
        bonded = c.bonded[: c.n] == 1
        np.maximum.at(self.node_damage, c.node[: c.n][bonded], c.damage[: c.n][bonded])
        return self.node_damage

    def broken_fraction(self) -> float:
        """Fraction of the initial bonds that have broken (D = 1) [1]."""
        if self.initial_bonds == 0:
            return 0.0
        return float((self.bond_damage()[self.node_bonded] >= 1.0).sum() / self.initial_bonds)

    def critical_time_step(self, _points_current: bool = False) -> float:
        """Largest stable step for the current contacts, strips, damping and masses [s]
        (Gershgorin bounds on stiffness and damping, see
        :func:`~labquake.solver.integration._dynamics_kernels.critical_time_step`)."""
        m = self.model
        c = self.contacts
        if not _points_current:  # (right after a rebuild they are)
            self._update_points()
        row = np.zeros((m.n_points, 2))
        row_c = np.zeros((m.n_points, 2))
        fem_row_sums(
            m.tri, m.tri_dndx, m.tri_area, m.tri_lam, m.tri_mu, m.tri_beta, m.corotational,
            m.point_q, m.point_invm, row, row_c,
        )  # fmt: skip
        # absorbing layers and dashpots: the rows of M^-1 (alpha M + C)
        dash = (
            np.abs(m.point_dashpot[:, [0, 1]]).sum(axis=1),
            np.abs(m.point_dashpot[:, [1, 2]]).sum(axis=1),
        )
        row_c += np.where(m.point_invm > 0, m.point_alpha, 0.0)[:, None]
        row_c += np.stack(dash, axis=1) * m.point_invm[:, None]
        return K.critical_time_step(
            m.body_q, m.body_invm, m.point_invm, m.vert_body, m.vert_point, self.vert_pos,
            self.vert_invm, self.node_pos, self.node_invm, m.node_weight, m.node_seg, m.node_xi,
            m.seg_a,
            m.seg_b, c.node, c.seg, c.t, c.lost, c.law, c.w, c.shift, c.n, self._bound_law(),
            m.spring_a,
            m.spring_b, m.spring_l0, m.spring_ea, row, row_c,
        )  # fmt: skip

    def stable_time_step(self, tol: float = 1e-3) -> float:
        """Largest stable step from the largest eigenvalues of the model's mass-scaled
        stiffness and damping operators [s] (ARPACK Lanczos on the same springs and
        dashpots that :meth:`critical_time_step` bounds row by row).

        The Gershgorin bound is safe but conservative: on the demo sawcut the true limit is
        about twice it (docs/solver.md).  Here λ_K and λ_C are the eigenvalues
        themselves (to ``tol``, relative), combined as in the bound:
        Δt = (√(4 λ_K + λ_C²) − λ_C) / λ_K.
        """
        from scipy.sparse.linalg import LinearOperator, eigsh

        m = self.model
        c = self.contacts
        self._update_points()
        nb, npt = m.n_bodies, m.n_points
        y_body = np.zeros((nb, 3))
        y_point = np.zeros((npt, 2))
        args = (
            m.body_q, m.body_invm, m.point_invm, m.vert_body, m.vert_point, self.vert_pos,
            self.vert_invm, self.node_pos, self.node_invm, m.node_weight, m.node_seg,
            m.node_xi, m.seg_a, m.seg_b, c.node, c.seg, c.t, c.lost, c.law, c.w, c.shift, c.n,
            self._bound_law(), m.spring_a, m.spring_b, m.spring_l0, m.spring_ea, m.tri, m.tri_dndx,
            m.tri_area, m.tri_lam, m.tri_mu, m.tri_beta, m.point_alpha, m.point_dashpot,
        )  # fmt: skip

        def largest(damping):
            def matvec(x):
                x = np.ascontiguousarray(x, dtype=float).ravel()
                K.operator_apply(damping, x[: 3 * nb].reshape(nb, 3),
                                 x[3 * nb :].reshape(npt, 2), y_body, y_point, *args)  # fmt: skip
                return np.concatenate([y_body.ravel(), y_point.ravel()])

            n = 3 * nb + 2 * npt
            op = LinearOperator((n, n), matvec=matvec, dtype=float)
            v0 = np.random.default_rng(0).standard_normal(n)  # reproducible
            if not np.any(matvec(v0)):
                return 0.0  # no such springs or dashpots (e.g. undamped)
            return float(eigsh(op, k=1, which="LA", tol=tol, v0=v0,
                               return_eigenvectors=False)[0])  # fmt: skip

        lam = largest(False) * (1.0 + tol)
        if lam <= 0.0:
            return np.inf
        lam_c = max(largest(True), 0.0) * (1.0 + tol)
        return float((np.sqrt(4.0 * lam + lam_c * lam_c) - lam_c) / lam)

    def use_eigen_step_bound(self) -> float:
        """Check steps against the eigenvalue bound (:meth:`stable_time_step`) from now on,
        not the Gershgorin one; returns the eigenvalue bound [s].

        The check after each contact rebuild stays cheap: it scales the Gershgorin bound by
        the ratio of the two measured here, and measures the eigenvalues again only when
        the step exceeds that scaled bound (contacts formed since)."""
        limit = self.stable_time_step()
        self.step_ratio = max(limit / self.critical_time_step(), 1.0)
        return limit

    def check_time_step(self, dt: float, _points_current: bool = False,
                        _gershgorin: float | None = None) -> None:  # fmt: skip
        """Raise :class:`TimeStepError` when ``dt`` exceeds the critical step."""
        if not (np.isfinite(dt) and dt > 0):
            raise TimeStepError(f"time step is {dt!r} s; expected a positive number")
        # (_gershgorin: the bound measured on the device, the CPU's bits)
        gershgorin = (self.critical_time_step(_points_current) if _gershgorin is None
                      else _gershgorin)  # fmt: skip
        limit = self.step_ratio * gershgorin
        if dt > limit and self.step_ratio > 1.0:
            limit = self.stable_time_step()  # measured again on the current contacts
            self.step_ratio = max(limit / gershgorin, 1.0)
        if dt > limit:
            raise TimeStepError(
                f"time step {dt:.6g} s exceeds the critical step {limit:.6g} s of the current "
                f"contacts and masses; use dt <= {limit:.6g} s"
            )

    def hold_points(self, points, directions=(0, 1), velocity: float | None = None) -> None:
        """Prescribe the velocity of some points in some directions (0: x, 1: y).

        The held directions keep ``velocity`` [m/s] (default: their current velocity)
        whatever the forces; the work the forces do on them counts as external work.
        """
        points = np.atleast_1d(np.asarray(points, np.int64))
        for d in np.atleast_1d(directions):
            if d not in (0, 1):
                raise ValueError(f"direction is {d!r}; expected 0 (x) or 1 (y)")
            self.point_hold[points, d] = True
            if velocity is not None:
                self.set_point_velocity(points, d, velocity)
        self._group_arrays()

    def add_rigid_group(self, points) -> int:
        """Make some points move as one rigid translation (a plate); returns the group id.

        In a direction held by :meth:`hold_points` the group follows its prescribed
        velocity; in a free one its points share the mass-weighted mean velocity, so the
        group feels the sum of the forces on its points.  The points must start with a
        common velocity.
        """
        points = np.unique(np.asarray(points, np.int64))
        v = self.model.point_v[points]
        if points.size == 0 or np.ptp(v, axis=0).max() > 0:
            raise ValueError("a rigid group needs points that share one velocity")
        for k, group in enumerate(self.groups):
            shared = np.intersect1d(points, group)
            if shared.size:
                raise ValueError(
                    f"points {shared[:5].tolist()}{' ...' if shared.size > 5 else ''} are "
                    f"in rigid group {k} already; expected disjoint groups (a point moves "
                    "with one rigid group)"
                )
        self.groups.append(points)
        self._group_arrays()
        return len(self.groups) - 1

    def _group_arrays(self):
        sizes = [g.size for g in self.groups]
        self.group_ptr = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.group_points = (np.concatenate(self.groups) if self.groups
                             else np.zeros(0, np.int64))  # fmt: skip
        self.group_free = np.array(
            [~self.point_hold[g].any(axis=0) for g in self.groups], bool
        ).reshape(-1, 2)
        self._split_arrays = None  # (_group_damping: made again from these)

    def body_reaction(self, points) -> np.ndarray:
        """(x, y) force the body exerts on some points (a plate) [N/m]: their elastic,
        Rayleigh, absorbing and contact forces summed (what ``servo_update`` reads too)."""
        cats = [K.CAT_FEM, K.CAT_VISCOUS, K.CAT_ABSORB, K.CAT_CONTACT]
        return self.point_fcat[np.asarray(points, np.int64)][:, cats].sum(axis=(0, 1))

    def set_servo(self, points, target_force: float, stiffness: float, response_time: float,
                  max_speed: float, every: int) -> None:  # fmt: skip
        """Servo-control the y velocity of held ``points`` (a plate) inside the time loop:
        every ``every`` steps :math:`v = -(F^* - F) / (k \tau)`, capped at ``max_speed``,
        with F the y force the body exerts on them, F* = ``target_force`` [N/m], k the
        ``stiffness`` [N/m per m] behind them and τ the ``response_time`` [s]
        (:func:`~labquake.solver.integration._dynamics_kernels.servo_update`)."""
        for name, v in (("stiffness", stiffness), ("response_time", response_time),
                        ("max_speed", max_speed)):  # fmt: skip
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"servo {name} is {v!r}; expected a positive number")
        if int(every) < 1:
            raise ValueError(f"servo every is {every!r} steps; expected >= 1")
        points = np.unique(np.asarray(points, np.int64))
        if not self.point_hold[points, 1].all():
            raise ValueError("servo points must be held in y (hold_points) first")
        self.servo_points = points
        self.servo_params = np.array([int(every), float(target_force),
                                      float(stiffness) * float(response_time),
                                      float(max_speed)])  # fmt: skip

    def set_point_velocity(self, points, direction: int, velocity: float) -> None:
        """Set the velocity of held points (a plate switched to velocity control); the
        kinetic energy this adds or removes counts as external work."""
        points = np.atleast_1d(np.asarray(points, np.int64))
        m = self.model
        mass = 1.0 / m.point_invm[points]
        before = 0.5 * np.sum(mass * m.point_v[points, direction] ** 2)
        m.point_v[points, direction] = float(velocity)
        after = 0.5 * np.sum(mass * m.point_v[points, direction] ** 2)
        self.work[K.W_BOUNDARY] += after - before

    def contact_forces_of_law(self, law: int, damping: bool = True):
        """Forces of the contacts of one law alone at the current state (the state of the
        contacts is not changed): point forces (n_points, 2) and body forces
        (n_bodies, 3) [N/m], elastic plus, with ``damping``, the dashpots.

        The contacts are evaluated again at the positions of the last step, so a contact
        that slid in that step sits on its limit with no slip left to make: a frictional
        one counts as sticking, and its tangential dashpot, off while it slid, comes back
        on.  ``damping=False`` gives the elastic (static) forces alone, which is what a
        measure of equilibrium wants."""
        from ..contact._kernels import contact_forces, scatter_node_forces

        m = self.model
        c = self.contacts
        sel = np.flatnonzero(c.law[: c.n] == law)
        arrays = [a[: c.n][sel].copy() for a in c.kernel_arrays()]
        table = self.law if damping else self._law_without_dashpots()
        node_f = np.zeros_like(self.node_f)
        vert_f = np.zeros_like(self.vert_f)
        acc = np.zeros_like(self.acc)
        self._update_points()
        contact_forces(
            self.node_pos, self.node_vel, self.node_invm, m.node_weight, self.vert_pos,
            self.vert_vel, self.vert_invm, m.seg_a, m.seg_b, m.seg_next, m.seg_prev,
            self.seg_corner, *arrays,
            sel.size, table, _NO_DAMP, node_f, vert_f, acc, True,
        )  # fmt: skip
        scatter_node_forces(self.node_va, self.node_vb, m.node_xi, node_f, vert_f)
        body_fcat = np.zeros((m.n_bodies, K.N_CAT, 3))
        point_fcat = np.zeros((m.n_points, K.N_CAT, 2))
        K.gather_contact_forces(m.body_q, m.vert_body, m.vert_point, self.vert_pos, vert_f,
                                body_fcat, point_fcat)  # fmt: skip
        return (point_fcat[:, K.CAT_CONTACT] + point_fcat[:, K.CAT_DAMPING],
                body_fcat[:, K.CAT_CONTACT] + body_fcat[:, K.CAT_DAMPING])  # fmt: skip

    def set_pressure(self, segments, pressure) -> None:
        """Follower pressure [Pa] on the right-hand (outward) face of the given segments
        (e.g. the lateral skin); a negative value loads the left face (a membrane's outer
        face)."""
        self.press_seg = np.ascontiguousarray(segments, dtype=np.int64)
        self.press_p = np.broadcast_to(np.asarray(pressure, float), self.press_seg.shape).copy()

    # -- time loop ------------------------------------------------------------------------
    def kernel_groups(self, invm2=None) -> dict:
        """The time loop's and the force pass's arguments, grouped and named
        (:mod:`~labquake.solver.integration._dynamics_kernels`: ``Bodies``, ``Points``,
        ``Geometry``, ``Strips``, ``Contacts``, ``Loads``, ``Buffers``, ``Elements``,
        ``Absorbing``, ``Threads``), each built by field name from the simulation's arrays
        (views, not copies).  ``invm2``: the points' inverse mass per direction with the
        held directions at 0 (the time loop's; default: ``point_invm`` on both)."""
        m = self.model
        c = self.contacts
        if invm2 is None:
            invm2 = np.repeat(m.point_invm[:, None], 2, axis=1)
        rec, parallel, node_cuts, vert_cuts, *plan = self._contact_threads()
        return {
            "bodies": K.Bodies(q=m.body_q, v=m.body_v, invm=m.body_invm, q_ref=self.body_q_ref,
                               radius=m.body_radius),
            "points": K.Points(q=m.point_q, v=m.point_v, invm=m.point_invm, invm2=invm2,
                               q_ref=self.point_q_ref),
            "geometry": K.Geometry(
                vert_body=m.vert_body, vert_local=m.vert_local, vert_point=m.vert_point,
                vert_pos=self.vert_pos, vert_vel=self.vert_vel, vert_invm=self.vert_invm,
                node_va=self.node_va, node_vb=self.node_vb, node_xi=m.node_xi,
                node_pos=self.node_pos, node_vel=self.node_vel, node_invm=self.node_invm,
                node_w=m.node_weight, seg_a=m.seg_a, seg_b=m.seg_b, seg_next=m.seg_next,
                seg_prev=m.seg_prev, seg_corner=self.seg_corner,
            ),
            "strips": K.Strips(a=m.spring_a, b=m.spring_b, l0=m.spring_l0, ea=m.spring_ea),
            "contacts": K.Contacts(
                node=c.node, body=c.body, seg=c.seg, t=c.t, dn=c.dn, dt=c.dt, pn=c.pn,
                pt=c.pt, damage=c.damage, dmax=c.dmax, slip=c.slip, lost=c.lost, law=c.law,
                w=c.w, shift=c.shift, n=c.n, laws=self.law, damp=self._damping_arrays(),
            ),
            "loads": K.Loads(press_seg=self.press_seg, press_p=self.press_p,
                             global_damping=self.global_damping),
            "buffers": K.Buffers(node_f=self.node_f, vert_f=self.vert_f, acc=self.acc),
            "elements": K.Elements(tri=m.tri, dndx=m.tri_dndx, area=m.tri_area, lam=m.tri_lam,
                                   mu=m.tri_mu, beta=m.tri_beta, corotational=m.corotational),
            "absorbing": K.Absorbing(alpha=m.point_alpha, dashpot=m.point_dashpot,
                                     vref=m.point_vref, vref_src=m.point_vref_src),
            "threads": K.Threads(rec, parallel, node_cuts, vert_cuts, *plan),
        }  # fmt: skip

    def _contact_threads(self):
        """The contact kernel's scratch, whether to run it on numba's threads
        (:func:`~labquake.solver.contact._kernels_parallel.contact_forces_parallel`, the
        same bits as the serial kernel), the node and vertex ranges of the threaded
        scatter and gather
        (:func:`~labquake.solver.integration._dynamics_kernels.owner_cuts`) and the
        kernel's :func:`~labquake.solver.contact._kernels_parallel.chunk_plan` of the
        current contacts (made once per contact list, dummies for the serial kernel).
        ``parallel_contacts`` True or False, or None (the default) for "when numba has
        more than one thread (``numba.set_num_threads``, ``NUMBA_NUM_THREADS``) and there
        are at least ``PARALLEL_MIN_CONTACTS`` contacts".  Below that a step's threads
        spend more time meeting than working, and on a busy machine a step waits for a
        descheduled thread: small scenes stay serial.  Measured on a 2-core Xeon, the
        kernel runs 1.6-1.8x as fast on two threads at 1.4e5 contacts and at 4.3e5 (the
        full sawcut-S45), docs/performance.md.  A model that breaks what the threads' order
        relies on (:func:`thread_safe_model`) always runs serially."""
        n_jobs = self._threads()
        cap = self.contacts.capacity if n_jobs else 1
        if getattr(self, "_contact_rec", None) is None or self._contact_rec.shape[1] < cap:
            self._contact_rec = np.zeros((REC_ROWS, cap))
        if n_jobs not in self._owner_cuts:
            m = self.model
            self._owner_cuts[n_jobs] = tuple(K.owner_cuts(owner, max(n_jobs, 1))
                                             for owner in (m.node_body, m.vert_body))  # fmt: skip
        plan = self._chunk_plans.get(n_jobs)
        if n_jobs and (plan is None or plan[0][-1] != self.contacts.n):
            # (a list edited in place, not through the setter, must not reuse a plan)
            self._chunk_plans.pop(n_jobs, None)
        if n_jobs not in self._chunk_plans:
            c = self.contacts
            self._chunk_plans[n_jobs] = (
                chunk_plan(c.node, c.body, c.n, n_jobs) if n_jobs else _NO_PLAN
            )
        return self._contact_rec, n_jobs, *self._owner_cuts[n_jobs], *self._chunk_plans[n_jobs]

    def _threads(self) -> int:
        """numba's thread count when the contacts run on threads (see
        :meth:`_contact_threads`), else 0."""
        import numba

        parallel = self.parallel_contacts
        if parallel is None:
            n = self.contacts.n
            parallel = numba.get_num_threads() > 1 and n >= PARALLEL_MIN_CONTACTS
        parallel = bool(parallel) and numba.get_num_threads() > 1
        if parallel and self._thread_safe is None:
            self._thread_safe = thread_safe_model(self.model)
        return numba.get_num_threads() if parallel and self._thread_safe else 0

    def _forces(self):
        g = self.kernel_groups()
        self.stuck_walks += K.compute_forces(
            g["bodies"], self.body_fcat, g["points"], self.point_fcat, g["geometry"],
            g["strips"], g["contacts"], g["loads"], g["buffers"], g["elements"],
            g["absorbing"], g["threads"], True,
        )  # fmt: skip

    def run(self, n_steps: int, record_energy: bool = False):
        """Advance ``n_steps`` steps, rebuilding the contact list when motion requires.

        Returns
        -------
        ndarray of shape (n_steps, 4) or None
            With ``record_energy``: kinetic, elastic CZM, elastic frictional-contact and
            strip strain energy after each step [J/m].
        """
        sampler = self.sampler if self.sampler is not None else _NO_SAMPLER
        if sampler.full():  # (full already: emptied first, or the kernel writes past them)
            sampler.on_full()
            check_emptied(sampler)
        if self._device == "cuda":
            return self._device_stepper().run(n_steps, record_energy, sampler)
        m = self.model
        out = np.zeros((n_steps if record_energy else 0, 4))
        invm2 = np.repeat(m.point_invm[:, None], 2, axis=1)
        invm2[self.point_hold] = 0.0
        rebuild_distance = self.rebuild_distance
        done = 0
        group_damping = self._group_damping()
        while done < n_steps:
            rec = out[done:] if record_energy else out
            # (None: the loop without the split pass, see run_steps; the kernel's c_damp,
            # the array _geometry hands the contact kernel, regrown by a rebuild)
            split_damp = self._damping_arrays() if self._damping == "split" else None
            g = self.kernel_groups(invm2)
            steps, stuck = K.run_steps(
                n_steps - done, self.dt, rebuild_distance, g["bodies"], self.body_fcat,
                self.body_fcat_old, g["points"], self.point_fcat, self.point_fcat_old,
                g["geometry"], g["strips"], g["contacts"], g["loads"], g["buffers"],
                g["elements"], g["absorbing"], g["threads"],
                K.Groups(self.group_ptr, self.group_points, self.group_free, *group_damping),
                split_damp, self.work, rec, self.steps, self.time,
                K.Servo(points=self.servo_points, params=self.servo_params),
                K.Stations(*sampler.kernel_arrays()),
            )  # fmt: skip
            done += steps
            self.steps += steps
            self.time += steps * self.dt
            self.stuck_walks += stuck
            if sampler.full():
                sampler.on_full()  # the caller empties the buffers; no rebuild for it
                check_emptied(sampler)
            moved = K.max_displacement(
                m.body_q, self.body_q_ref, m.body_radius, m.point_q, self.point_q_ref
            )
            if moved != moved:  # (run_steps stopped at the step that made it)
                raise self.non_finite_error()
            if self._dropped and 2.0 * moved >= self._drop_gap:
                self._check_dropped(moved)
            if moved > rebuild_distance:
                # (run_steps stops early for this, or for full station buffers) the forces
                # of the current state stay valid: the new list holds the same live
                # contacts, plus lost ones that carry nothing
                self._rebuild()
                self.check_time_step(self.dt, _points_current=True)
        return out if record_energy else None

    def non_finite_error(self) -> NonFiniteState:
        """The error of a state whose positions are no longer finite, naming the first
        bodies and points that are not and what to change."""
        m = self.model
        bodies = np.flatnonzero(~np.isfinite(m.body_q).all(axis=1))
        points = np.flatnonzero(~np.isfinite(m.point_q).all(axis=1))
        return NonFiniteState(
            f"non-finite positions at t = {self.time:.6g} s (step {self.steps}): "
            f"{bodies.size} bodies (first {bodies[:5].tolist()}) and {points.size} "
            f"continuum points (first {points[:5].tolist()}); the run blew up: the time "
            f"step ({self.dt:.3g} s) is too large for the contacts' stiffness, or a body "
            "was thrown out of the sample; lower the scene's time_step"
        )

    def _device_stepper(self):
        """The device's time loop (made once, on the first call)."""
        if self._stepper is None:
            from ._cuda_kernels import DeviceStepper

            self._stepper = DeviceStepper(self)
        return self._stepper

    def _check_dropped(self, moved):
        """A point moved at least half the drop gap since the last rebuild (in the step
        that passed the rebuild distance): bound the left-out contacts' distances again at
        the current positions, count and report those that may be touching (the rebuild
        that follows finds them again: they miss this step's force, and act from the next
        one on, one step late); returns how many."""
        m = self.model
        node, seg, shift = self._dropped
        # (the step's force evaluation left node_pos and vert_pos at these positions)
        gap = separation_bound(self.node_pos, self.vert_pos, m.seg_a, m.seg_b, m.seg_next,
                               m.seg_prev, node, seg, shift, node.size)  # fmt: skip
        return self._report_late_drops(moved, int((gap <= 0.0).sum()))

    def _report_late_drops(self, moved, late):
        """Count, and the first time say, ``late`` left-out contacts that may touch."""
        if late == 0:
            return 0
        if self.drop_overshoots == 0:
            warnings.warn(
                f"a point moved {moved:.3g} m since the last rebuild in the step that ended "
                f"at t = {self.time:.6g} s, at least half the gap {self._drop_gap:.3g} m "
                f"past which lost contacts were left out of the list: {late} of them may "
                "touch, and act one step late (Simulation.lost_drop; counted in "
                "drop_overshoots)",
                RuntimeWarning,
                stacklevel=3,
            )
        self.drop_overshoots += late
        return late

    # -- energies -------------------------------------------------------------------------
    def kinetic_energy(self) -> float:
        m = self.model
        return K.kinetic_energy(m.body_v, m.body_invm, m.point_v, m.point_invm)

    def elastic_energy(self) -> float:
        """Energy stored in the contacts, the membrane strips and the elements [J/m]."""
        return float(
            self.acc[ACC_ELASTIC : ACC_ELASTIC + N_LAWS].sum()
            + self.acc[ACC_STRIP]
            + self.acc[ACC_FEM]
        )

    def energies(self) -> dict:
        """Energy terms of the balance so far [J/m] and its residual."""
        kin = self.kinetic_energy()
        el = [float(x) for x in self.acc[ACC_ELASTIC : ACC_ELASTIC + N_LAWS]]
        e_strip = float(self.acc[ACC_STRIP])
        e_fem = float(self.acc[ACC_FEM])
        w = self.work
        damage = w[K.W_BOND + LAW_CZM] - el[LAW_CZM]
        plate_friction = w[K.W_BOND + LAW_WALL] - el[LAW_WALL]
        membrane_friction = w[K.W_BOND + LAW_MEMBRANE] - el[LAW_MEMBRANE]
        block_friction = w[K.W_BOND + LAW_BLOCK] - el[LAW_BLOCK]
        # the tie is elastic: its gap-space work minus its stored energy is the error of
        # the trapezoid rule on it (expected ~0), kept in the balance
        tie = w[K.W_BOND + LAW_TIE] - el[LAW_TIE]
        friction = plate_friction + membrane_friction + block_friction
        damping = w[K.W_DAMPING] + w[K.W_GLOBAL_DAMPING] + w[K.W_VISCOUS]
        # the absorbing forces' work splits into dissipation, -f . (v - v_ref) >= 0, and
        # the work the driving plates do through them, f . v_ref, which is external
        absorbed = float(w[K.W_ABSORB] + w[K.W_ABSORB_REF])
        external = w[K.W_BOUNDARY] + w[K.W_PRESSURE] + w[K.W_ABSORB_REF]
        stored = sum(el) + e_strip + e_fem
        total = kin + stored + damping + damage + friction + tie + absorbed
        return {
            "kinetic_energy": kin,
            "strain_energy": stored,
            "membrane_strain_energy": e_strip,
            "continuum_strain_energy": e_fem,
            "damping_work": damping,
            "rayleigh_damping_work": float(w[K.W_VISCOUS]),
            "absorbed_work": absorbed,
            "damage_work": damage,
            "friction_work": friction,
            "membrane_friction_work": membrane_friction,
            "block_friction_work": block_friction,
            "tie_work": tie,
            "pressure_work": float(w[K.W_PRESSURE]),
            "external_work": external,
            "residual": total - self.initial_energy - external,
            "scale": max(
                abs(kin)
                + stored
                + abs(damping)
                + abs(damage)
                + abs(friction)
                + abs(tie)
                + abs(absorbed)
                + abs(external),
                abs(self.initial_energy),
            ),
        }


# the chunk plan argument of the serial kernel's runs (unused there)
# the contact kernel's c_damp with explicit damping (dashpots as forces inside the step)
_NO_DAMP = np.zeros((0, 4))
_NO_PLAN = (np.zeros(1, np.int64), np.zeros(0, np.int64), np.zeros(1, np.int64),
            np.full(1, -1, np.int64))  # fmt: skip


class _NoSampler:
    """The station arguments of the time loop when nothing is sampled (the same types as
    a real sampler's, so that the loop compiles once)."""

    def __init__(self):
        i, f = np.zeros(0, np.int64), np.zeros(0)
        self._arrays = (0, np.zeros((0, 2)), np.zeros(2), i, i, f, i, i, i, np.zeros(1, np.int64),
                        i, f, f, 0.0, np.zeros((1, 0)), np.zeros((1, 0)), np.zeros((1, 0)),
                        np.zeros((1, 0)), np.zeros(1), np.zeros(1), np.zeros(1),
                        np.zeros(1, np.int64))  # fmt: skip

    def kernel_arrays(self):
        return self._arrays

    def full(self):
        return False


_NO_SAMPLER = _NoSampler()
