"""Explicit dynamics of the rigid grains: the time loop, stability check, energy accounting.

Physics reference: Section II of the seed paper (explicit solver of MELODY) and the
"Stability and time step" section of PHYSICS.md.  Velocity Verlet (second order,
symplectic without damping) on (x, y, θ) of every body; contact damping γ; optional global
(mass-proportional) damping for quasi-static stages.

Energy balance, all per unit width [J/m]:

.. math::

    K + E_{el} + W_{damp} + W_{damage} + W_{friction} = K_0 + E_{el,0} + W_{ext},

with :math:`W_{damage}` the work done on the cohesive bonds (integrated in gap space) minus
their stored energy, :math:`W_{friction}` the same for the frictional plate contacts, and
:math:`W_{ext}` the work of the plates and of the confining pressure.  Body-side and
gap-side work are computed independently, so the closing of the balance checks the
kinematics of the contacts, not only the integrator.
"""

from __future__ import annotations

import numpy as np

from . import _dynamics_kernels as K
from ._contact_kernels import ACC_N
from .contacts import ContactHistory, rebuild_contacts
from .czm import CZMParams

__all__ = ["Simulation", "TimeStepError"]


class TimeStepError(ValueError):
    """A time step above the critical step of the current contacts was requested."""


class Simulation:
    """Time integration of a :class:`~labquake.solver.model.Model`.

    Parameters
    ----------
    model : Model
        Bodies and geometry (modified in place as the run advances).
    czm : CZMParams
        Grain–grain contact law.
    dt : float
        Time step [s]; refused (:class:`TimeStepError`) above the critical step.
    margin : float, optional
        Verlet margin [m] (default: max(0.1 d, 1.5 δ_loss)); must exceed δ_loss so that a
        contact leaves the list only once lost.
    wall_stiffness, wall_friction, wall_gamma : float
        Plate contacts: penalty stiffness [Pa/m] (default the CZM k), Coulomb friction and
        damping ratio.
    global_damping : float
        Mass-proportional damping rate [1/s] (0: none).
    capacity : int, optional
        Initial contact capacity (grows as needed).
    """

    def __init__(
        self,
        model,
        czm: CZMParams,
        dt: float,
        *,
        margin: float | None = None,
        wall_stiffness: float | None = None,
        wall_friction: float = 0.3,
        wall_gamma: float | None = None,
        global_damping: float = 0.0,
        capacity: int | None = None,
        bond: bool = True,
    ):
        self.model = model
        self.czm = czm
        d = model.grain_size
        self.margin = max(0.1 * d, 1.5 * czm.delta_loss) if margin is None else float(margin)
        if self.margin <= czm.delta_loss:
            raise ValueError(
                f"margin is {self.margin!r} m; expected > delta_loss = {czm.delta_loss!r} m "
                "(a live contact must never leave the Verlet list)"
            )
        k_w = czm.k if wall_stiffness is None else float(wall_stiffness)
        g_w = czm.gamma if wall_gamma is None else float(wall_gamma)
        self.law = np.zeros((2, 8))
        self.law[0, :7] = [czm.k, czm.p_lim, czm.p_res, czm.delta_lim, czm.delta_res,
                           czm.delta_loss, czm.gamma]  # fmt: skip
        self.law[1, :3] = [k_w, wall_friction, g_w]
        self.global_damping = float(global_damping)
        nb = model.n_bodies
        self.vert_pos = model.vertex_positions()
        self.vert_vel = np.zeros_like(self.vert_pos)
        self.node_pos = model.node_positions()
        self.node_vel = np.zeros_like(self.node_pos)
        self.node_f = np.zeros((self.node_pos.shape[0], 4))
        self.vert_f = np.zeros((self.vert_pos.shape[0], 4))
        self.body_tcorr = np.zeros((nb, 2))
        self.body_fcat = np.zeros((nb, K.N_CAT, 3))
        self.body_fcat_old = np.zeros_like(self.body_fcat)
        self.acc = np.zeros(ACC_N)
        self.work = np.zeros(K.W_N)
        self.press_seg = np.zeros(0, np.int64)
        self.press_p = np.zeros(0)
        self.time = 0.0
        self.steps = 0
        self.rebuilds = 0
        self.retained_live = 0
        self.dropped_live = 0
        self.stuck_walks = 0
        self.contacts = ContactHistory.empty(capacity or 6 * self.node_pos.shape[0])
        self._rebuild(initial=bond)
        self.dt = float(dt)
        self.check_time_step(self.dt)
        self._forces()
        self.initial_energy = self.kinetic_energy() + self.elastic_energy()

    # -- contacts -------------------------------------------------------------------------
    def _rebuild(self, initial: bool = False):
        m = self.model
        K.update_points(m.body_q, m.body_v, m.vert_local, m.vert_body, self.vert_pos, self.vert_vel)
        K.update_points(m.body_q, m.body_v, m.node_local, m.node_body, self.node_pos, self.node_vel)
        old = self.contacts
        live = (old.lost[: old.n] == 0) & ((old.law[: old.n] == 0) | (old.dn[: old.n] < 0))
        live_keys = old.keys(m.n_bodies)[live]
        self.contacts, report = rebuild_contacts(
            self.contacts, m, self.node_pos, self.vert_pos, self.margin, self.czm.delta_lim,
            initial=initial,
        )  # fmt: skip
        self.retained_live += report.retained
        # invariant: a live contact is never dropped (checked, not assumed)
        self.dropped_live += int((~np.isin(live_keys, self.contacts.keys(m.n_bodies))).sum())
        self.rebuilds += 1
        self.body_q_ref = m.body_q.copy()
        self.last_report = report

    def critical_time_step(self) -> float:
        """Largest stable step for the current contacts and masses [s] (a safe bound)."""
        m = self.model
        c = self.contacts
        return K.critical_time_step(
            m.body_q, m.body_invm, self.node_pos, m.node_body, m.seg_body, c.node, c.seg,
            c.lost, c.law, c.w, c.n, self.law[0, 0], self.law[1, 0],
            max(self.law[0, 6], self.law[1, 2]),
        )  # fmt: skip

    def check_time_step(self, dt: float) -> None:
        """Raise :class:`TimeStepError` when ``dt`` exceeds the critical step."""
        limit = self.critical_time_step()
        if not (np.isfinite(dt) and dt > 0):
            raise TimeStepError(f"time step is {dt!r} s; expected a positive number")
        if dt > limit:
            raise TimeStepError(
                f"time step {dt:.6g} s exceeds the critical step {limit:.6g} s of the current "
                f"contacts and masses; use dt <= {limit:.6g} s"
            )

    def set_pressure(self, segments, pressure) -> None:
        """Follower pressure [Pa] on the given segments (e.g. the lateral skin)."""
        self.press_seg = np.ascontiguousarray(segments, dtype=np.int64)
        self.press_p = np.broadcast_to(np.asarray(pressure, float), self.press_seg.shape).copy()

    # -- time loop ------------------------------------------------------------------------
    def _args(self):
        m = self.model
        return (
            m.body_q, m.body_v, m.body_invm, m.body_mass, self.body_fcat, m.vert_body,
            m.vert_local, self.vert_pos, self.vert_vel, m.node_body, m.node_local,
            self.node_pos, self.node_vel, m.seg_a, m.seg_b, m.seg_body, m.seg_next, m.seg_prev,
            *self.contacts.kernel_arrays(), self.contacts.n, self.law, self.press_seg,
            self.press_p, self.global_damping, self.node_f, self.vert_f, self.body_tcorr,
            self.acc,
        )  # fmt: skip

    def _forces(self):
        self.stuck_walks += K.compute_forces(*self._args())

    def run(self, n_steps: int, record_energy: bool = False):
        """Advance ``n_steps`` steps, rebuilding the contact list when motion requires.

        Returns
        -------
        ndarray of shape (n_steps, 3) or None
            With ``record_energy``: kinetic, elastic CZM and elastic plate energy after each
            step [J/m].
        """
        m = self.model
        out = np.zeros((n_steps if record_energy else 0, 3))
        done = 0
        while done < n_steps:
            rec = out[done:] if record_energy else out
            steps, stuck = K.run_steps(
                n_steps - done, self.dt, 0.5 * (self.margin - self.czm.delta_loss),
                m.body_q, m.body_v, m.body_invm, m.body_mass, self.body_fcat,
                self.body_fcat_old, self.body_q_ref, m.body_radius, m.vert_body, m.vert_local,
                self.vert_pos, self.vert_vel, m.node_body, m.node_local, self.node_pos,
                self.node_vel, m.seg_a, m.seg_b, m.seg_body, m.seg_next, m.seg_prev,
                *self.contacts.kernel_arrays(), self.contacts.n, self.law, self.press_seg,
                self.press_p, self.global_damping, self.node_f, self.vert_f, self.body_tcorr,
                self.acc, self.work, rec,
            )  # fmt: skip
            done += steps
            self.steps += steps
            self.time += steps * self.dt
            self.stuck_walks += stuck
            if done < n_steps or K.max_displacement(
                m.body_q, self.body_q_ref, m.body_radius
            ) > 0.5 * (self.margin - self.czm.delta_loss):
                # the forces of the current state stay valid: the new list holds the same
                # live contacts, plus lost ones that carry nothing
                self._rebuild()
                self.check_time_step(self.dt)
        return out if record_energy else None

    # -- energies -------------------------------------------------------------------------
    def kinetic_energy(self) -> float:
        return K.kinetic_energy(self.model.body_v, self.model.body_invm)

    def elastic_energy(self) -> float:
        return float(self.acc[2] + self.acc[3])

    def energies(self) -> dict:
        """Energy terms of the balance so far [J/m] and its residual."""
        kin = self.kinetic_energy()
        e_czm, e_wall = float(self.acc[2]), float(self.acc[3])
        w = self.work
        damage = w[K.W_BOND_CZM] - e_czm
        friction = w[K.W_BOND_WALL] - e_wall
        damping = w[K.W_DAMPING] + w[K.W_GLOBAL_DAMPING]
        external = w[K.W_BOUNDARY] + w[K.W_PRESSURE]
        total = kin + e_czm + e_wall + damping + damage + friction
        return {
            "kinetic_energy": kin,
            "strain_energy": e_czm + e_wall,
            "damping_work": damping,
            "damage_work": damage,
            "friction_work": friction,
            "external_work": external,
            "residual": total - self.initial_energy - external,
            "scale": max(
                abs(kin)
                + e_czm
                + e_wall
                + abs(damping)
                + abs(damage)
                + abs(friction)
                + abs(external),
                abs(self.initial_energy),
            ),
        }
