"""Checkpoints: the mutable state of a run, written right after a run-file flush.

A checkpoint holds exactly what a rebuilt model cannot derive from its scene and seed:
positions, velocities and inverse masses of bodies and points, the force carry-overs of the
integrator, the contact history, bond damage, the energy accumulators, the Verlet
references, held directions, the pressure set-up and global damping of the current stage,
time and counters, plus whatever the runner adds (stage position, station walking state,
writer row counts).  It is written to ``NAME.partial`` and renamed, so a run killed while
writing one keeps the previous.  A hash of the static model (geometry, masses, laws) is
stored with it: a resume on a model built differently (another scene, seed or version of
the builder) is refused instead of continuing from a state that does not belong to it.
"""

from __future__ import annotations

import hashlib
from dataclasses import fields
from pathlib import Path

import h5py
import numpy as np

from labquake._paths import replacing

from ..contact.history import ContactHistory

__all__ = ["CheckpointMismatch", "checkpoint_time", "model_hash", "read_checkpoint",
           "restore_simulation", "simulation_state", "write_checkpoint"]  # fmt: skip

_MODEL_MUTABLE = ("body_q", "body_v", "body_invm", "point_q", "point_v", "point_invm")
_MODEL_STATIC = ("vert_body", "vert_local", "vert_point", "seg_a", "seg_b", "node_seg",
                 "node_xi", "node_weight", "body_mass", "tri", "tri_dndx", "tri_area",
                 "tri_lam", "tri_mu", "point_alpha", "point_dashpot")  # fmt: skip
_SIM_ARRAYS = ("body_fcat", "body_fcat_old", "point_fcat", "point_fcat_old", "acc", "work",
               "press_seg", "press_p", "point_hold", "node_damage", "node_bonded",
               "body_q_ref", "point_q_ref", "law")  # fmt: skip
_SIM_SCALARS = ("time", "steps", "rebuilds", "retained_live", "dropped_live", "stuck_walks",
                "dt", "global_damping", "initial_energy", "initial_bonds",
                "step_ratio", "dropped_lost", "drop_overshoots")  # fmt: skip
_DROPPED = ("dropped_node", "dropped_seg", "dropped_shift")
# scalars added later, with the value a checkpoint written before them restores
_SIM_SCALAR_DEFAULTS = {"dropped_lost": 0, "drop_overshoots": 0}


class CheckpointMismatch(ValueError):
    """The checkpoint beside a run file is not its run's (another run, scene or model): the
    run cannot resume from it."""


def model_hash(model) -> str:
    """SHA-256 of the static arrays of a model (what a rebuild must reproduce)."""
    h = hashlib.sha256()
    for name in _MODEL_STATIC:
        a = np.ascontiguousarray(getattr(model, name))
        h.update(name.encode())
        h.update(str(a.dtype).encode() + str(a.shape).encode())
        h.update(a.tobytes())
    if getattr(model, "period", 0.0):  # (non-periodic models keep their earlier hashes)
        h.update(b"period" + np.float64(model.period).tobytes())
    return h.hexdigest()


def simulation_state(sim) -> dict:
    """The mutable state of a :class:`~labquake.solver.integration.dynamics.Simulation` (and its
    model) as a flat mapping of arrays and scalars."""
    m = sim.model
    out = {f"model/{k}": getattr(m, k) for k in _MODEL_MUTABLE}
    out.update({f"sim/{k}": getattr(sim, k) for k in _SIM_ARRAYS})
    out.update({f"sim/{k}": getattr(sim, k) for k in _SIM_SCALARS})
    c = sim.contacts
    for f in fields(ContactHistory):
        if f.name != "n":
            out[f"contacts/{f.name}"] = getattr(c, f.name)[: c.n]
    out["contacts/n"] = c.n
    out["contacts/capacity"] = c.capacity
    # the contacts the last rebuild left out (Simulation.lost_drop), for its overshoot check,
    # the gap it used and the setting (NaN: None)
    empty = (np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0))
    for name, a in zip(_DROPPED, sim._dropped or empty, strict=True):
        out[f"sim/{name}"] = a
    out["sim/drop_gap"] = np.nan if sim._drop_gap is None else sim._drop_gap
    out["sim/lost_drop"] = np.nan if sim.lost_drop is None else sim.lost_drop
    return out


def restore_simulation(sim, state: dict) -> None:
    """Overwrite a freshly built simulation's mutable state with ``state``."""
    m = sim.model
    for k in _MODEL_MUTABLE:
        getattr(m, k)[...] = state[f"model/{k}"]
    for k in _SIM_ARRAYS:
        setattr(sim, k, np.array(state[f"sim/{k}"]))
    for k in _SIM_SCALARS:
        v = state.get(f"sim/{k}", _SIM_SCALAR_DEFAULTS.get(k))
        if v is None:
            raise KeyError(f"sim/{k}")
        setattr(sim, k, type(getattr(sim, k))(v))
    n = int(state["contacts/n"])
    hist = ContactHistory.empty(int(state["contacts/capacity"]))
    for f in fields(ContactHistory):
        if f.name != "n" and f"contacts/{f.name}" in state:  # (no shift: not periodic)
            getattr(hist, f.name)[:n] = state[f"contacts/{f.name}"]
    hist.n = n
    sim.contacts = hist
    # the run goes on with its own lost_drop (a checkpoint from before it: the setting of
    # the simulation it is restored into, nothing left out, nothing to check)
    if "sim/lost_drop" in state:
        value = float(state["sim/lost_drop"])
        sim.lost_drop = None if np.isnan(value) else value
    dropped = tuple(np.array(state.get(f"sim/{k}", [])) for k in _DROPPED)
    gap = float(state.get("sim/drop_gap", np.nan))
    sim._dropped = dropped if dropped[0].size and not np.isnan(gap) else ()
    sim._drop_gap = gap if sim._dropped else None
    sim._group_arrays()  # the free directions of the plates follow the held ones
    sim._update_points()
    sim.seg_corner = sim._corner_bounds()


def write_checkpoint(path, state: dict, attrs: dict) -> Path:
    """Write ``state`` (arrays and scalars) and ``attrs`` to ``path`` atomically."""
    path = Path(path)
    with replacing(path) as tmp, h5py.File(tmp, "w") as f:
        for key, value in state.items():
            f.create_dataset(key, data=np.asarray(value))
        for key, value in attrs.items():
            f.attrs[key] = value
        f.flush()
    return path


def _open(path):
    """A checkpoint open for reading; one that is not HDF5 (cut short, or another file)
    is a ``ValueError`` naming it."""
    try:
        return h5py.File(path, "r")
    except OSError as exc:
        raise ValueError(
            f"checkpoint {str(path)!r} cannot be read as HDF5 ({exc}): it is damaged (cut "
            "short by a full disk or an interrupted copy?); the run cannot resume from it"
        ) from None


def checkpoint_time(path) -> float:
    """The simulated time [s] a checkpoint file resumes from."""
    with _open(path) as f:
        return float(f["sim/time"][()])


def read_checkpoint(path):
    """``(state, attrs)`` of a checkpoint file."""
    state = {}
    with _open(path) as f:

        def visit(name, obj):
            if isinstance(obj, h5py.Dataset):
                state[name] = obj[()]

        f.visititems(visit)
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    return state, attrs
