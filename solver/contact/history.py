"""Contact history in fixed-capacity arrays, rebuilt from the broad phase (Verlet list).

A contact is keyed by (node, partner body); its segment changes as the node walks along the
partner's contour, and its state (gaps, damage, slip offset, lost flag) survives rebuilds.
Arrays have a capacity; the broad-phase kernel reports overflow by returning more pairs
than fit, and :func:`rebuild_contacts` reallocates and repeats: nothing is dropped silently.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..model import KIND_CONTINUUM, KIND_GRAIN, KIND_MEMBRANE, KIND_PLATE
from ._kernels import (  # (the law codes also for callers that import them from here)
    LAW_BLOCK,  # noqa: F401
    LAW_CZM,
    LAW_MEMBRANE,  # noqa: F401
    LAW_TIE,
    LAW_WALL,  # noqa: F401
    broad_phase,
    broad_phase_parallel,
    compact,
    count_missing_sorted,
    init_fresh_contacts,
    match_sorted,
    separation_bound,
    take_matched,
)

# cell size of the broad phase over the grain size: each node scans the segments binned in
# its cell, each segment is binned in every cell its box grown by the margin overlaps.
# Measured on the 2-core Xeon (the same pairs at any size): 1e4 free grains 33 / 24 / 17 ms
# at 1.2 / 0.8 / 0.4 d; the full sawcut-S45 112 / 84 / 99 ms (its long continuum segments
# fill many small cells)
BROAD_CELL = 0.8

# cells of the broad phase's grid above which a rebuild is refused: its two counts of 8
# bytes a cell would take 4 GiB (a 20 x 40 mm sample in 8 um cells has 1.25e7)
MAX_SEARCH_CELLS = 2**28

__all__ = ["ContactHistory", "check_search_box", "count_missing", "live_contacts",
           "rebuild_contacts"]  # fmt: skip


def check_search_box(vert_pos, model, margin: float, cell: float) -> None:
    """Refuse a broad-phase grid of more than :data:`MAX_SEARCH_CELLS` cells over the
    finite vertices' box: a body thrown far out of the sample (a run blowing up) makes it
    grow with the square of its distance, into a ``MemoryError`` that names nothing.

    Raises
    ------
    RuntimeError
        Naming the box, the vertex farthest from the vertices' median and its body.
    """
    finite = np.isfinite(vert_pos).all(axis=1)
    if not finite.any():
        return
    period = float(model.period)
    p = vert_pos[finite]
    lo, hi = p.min(axis=0), p.max(axis=0)
    nx = max(int(period / cell), 1) if period > 0.0 else (hi[0] - lo[0] + 2 * margin) / cell + 1
    ny = (hi[1] - lo[1] + 2 * margin) / cell + 1
    if nx * ny <= MAX_SEARCH_CELLS:
        return
    far = np.hypot(*(p - np.median(p, axis=0)).T)
    k = int(np.argmax(far))
    v = int(np.flatnonzero(finite)[k])
    body = int(model.vert_body[v])
    owner = f"body {body}" if body >= 0 else f"point {int(model.vert_point[v])}"
    raise RuntimeError(
        f"the contact search's grid would have {nx * ny:.3g} cells over "
        f"{hi[0] - lo[0]:.3g} x {hi[1] - lo[1]:.3g} m (cells of {cell:.3g} m): vertex {v} "
        f"({owner}) is at ({p[k, 0]:.3g}, {p[k, 1]:.3g}) m, {far[k]:.3g} m "
        "from the vertices' median; a body thrown out of the sample, the run blowing up: "
        "lower the scene's time_step"
    )


@dataclass
class ContactHistory:
    """Struct of arrays of capacity ``capacity``; entries ``[:n]`` are live, sorted by key."""

    node: np.ndarray
    body: np.ndarray
    seg: np.ndarray
    t: np.ndarray
    dn: np.ndarray
    dt: np.ndarray
    pn: np.ndarray
    pt: np.ndarray
    damage: np.ndarray
    dmax: np.ndarray
    slip: np.ndarray
    lost: np.ndarray
    law: np.ndarray
    w: np.ndarray
    bonded: np.ndarray
    shift: np.ndarray = None  # x offset of the node's periodic image [m] (0: none)
    n: int = 0

    def __post_init__(self):
        if self.shift is None:  # histories written before periodic scenes existed
            self.shift = np.zeros(self.node.shape[0])

    @classmethod
    def empty(cls, capacity: int) -> ContactHistory:
        capacity = max(int(capacity), 1)
        ints = ("node", "body", "seg")
        small = ("lost", "law", "bonded")
        arrays = {}
        for f in fields(cls):
            if f.name == "n":
                continue
            dtype = np.int64 if f.name in ints else np.uint8 if f.name in small else np.float64
            arrays[f.name] = np.zeros(capacity, dtype=dtype)
        return cls(**arrays, n=0)

    @property
    def capacity(self) -> int:
        return self.node.shape[0]

    def kernel_arrays(self):
        """Arrays in the order the force kernels take them."""
        return (
            self.node, self.body, self.seg, self.t, self.dn, self.dt, self.pn, self.pt,
            self.damage, self.dmax, self.slip, self.lost, self.law, self.w, self.shift,
        )  # fmt: skip

    def keys(self, n_bodies: int) -> np.ndarray:
        return self.node[: self.n] * n_bodies + self.body[: self.n]


def count_missing(keys: np.ndarray, sorted_keys: np.ndarray) -> int:
    """How many of ``keys`` are not in ``sorted_keys`` (sorted, as a history's keys are):
    one walk along both lists when ``keys`` are sorted too, else a binary search each
    (where :func:`numpy.isin` hashes both lists)."""
    if sorted_keys.size == 0:
        return int(keys.size)
    if keys.size < 2 or bool(np.all(keys[1:] >= keys[:-1])):
        return int(count_missing_sorted(keys, sorted_keys))  # (a rebuild's: sorted too)
    pos = np.minimum(np.searchsorted(sorted_keys, keys), sorted_keys.size - 1)
    return int((sorted_keys[pos] != keys).sum())


def live_contacts(hist: ContactHistory) -> np.ndarray:
    """Mask of the contacts ``[:n]`` that carry or may carry a force, which a rebuild must
    never drop: cohesive bonds not lost, ties, frictional contacts in compression."""
    law = hist.law[: hist.n]
    live = (law == LAW_CZM) & (hist.lost[: hist.n] == 0)
    live |= law == LAW_TIE
    live |= (law != LAW_CZM) & (law != LAW_TIE) & (hist.dn[: hist.n] < 0)
    return live


@dataclass
class RebuildReport:
    """What a rebuild did: pairs found, new contacts (both counted before the drop below),
    live contacts kept although the broad phase no longer saw them, reallocations of the
    candidate arrays, and lost cohesive contacts left out because they cannot touch before
    the next rebuild (``drop_gap``): how many, and their nodes, segments and periodic
    shifts (``dropped``)."""

    found: int
    new: int
    retained: int
    reallocations: int
    dropped_lost: int = 0
    dropped: tuple = ()


def _gaps(node_pos, vert_pos, seg_a, seg_b, seg, shift=0.0):
    """Gaps and projection parameters of nodes on segments, in numpy: the reference of
    :func:`~labquake.solver.contact._kernels.init_fresh_contacts` (tests)."""
    node_pos = np.array(node_pos, dtype=float)
    node_pos[:, 0] += shift  # the node's periodic image facing the segment
    a = vert_pos[seg_a[seg]]
    b = vert_pos[seg_b[seg]]
    e = b - a
    length = np.hypot(e[:, 0], e[:, 1])
    tx, ty = e[:, 0] / length, e[:, 1] / length
    rel = node_pos - a
    t = (rel[:, 0] * tx + rel[:, 1] * ty) / length
    dn = rel[:, 0] * ty - rel[:, 1] * tx
    # beyond a corner: distance to the end vertex (as in the force kernel)
    dist_a = np.hypot(rel[:, 0], rel[:, 1])
    dist_b = np.hypot(*(node_pos - b).T)
    dn = np.where(t < 0, dist_a, np.where(t > 1, dist_b, dn))
    return dn, t


def rebuild_contacts(
    hist: ContactHistory,
    model,
    node_pos,
    vert_pos,
    margin: float,
    d_lim: float,
    *,
    bond_tolerance: float | None = None,
    initial: bool = False,
    candidate_capacity: int | None = None,
    spare: ContactHistory | None = None,
    n_jobs: int = 0,
    scratch: list | None = None,
    drop_gap: float | None = None,
    convex: np.ndarray | None = None,
    cohesive_share: float = 1.0,
):
    """New contact list from the broad phase, keeping the state of surviving contacts.

    Parameters
    ----------
    hist : ContactHistory
        Current contacts (may be empty).
    model : Model
        Geometry and ownership arrays.
    node_pos, vert_pos : ndarray of shape (n, 2)
        Current positions [m].
    margin : float
        Verlet margin [m]: every (node, body) pair closer than this becomes a contact.
    d_lim : float
        P_lim / k [m], the initial largest gap of an intact bond.
    bond_tolerance : float, optional
        ``initial=True`` only: pairs with ``|dn|`` below it whose node projects inside the
        segment are intact bonds (default 1e-9 d); other new grain pairs start lost, i.e.
        they become contacts born broken when they touch.
    initial : bool
        Create intact bonds (the start of a run).
    cohesive_share : float
        The share of the contact law each side of a grain–grain interface applies on its
        node's tributary length: 1 (``czm_weighting = "per_side"``, the default: the
        interface is twice as stiff and strong as the law) or 0.5 (``"shared"``: the
        interface is the law).  docs/physics.md, "Weighting".
    candidate_capacity : int, optional
        Initial capacity of the broad-phase output (for tests of the overflow path).
    spare : ContactHistory, optional
        A history (not ``hist``) whose arrays the result may reuse when they can hold it,
        overwriting them: a run alternates between two histories instead of allocating
        one per rebuild (fresh memory, touched for the first time, cost more than the rest
        of a rebuild at the scale of ``sawcut-S45``).  Otherwise the result gets a new
        history of capacity ``max(1.25 found + 16, hist.capacity)``.  A history handed in
        as ``spare`` is no snapshot any more: keep copies of its arrays, not the object.
    n_jobs : int
        Above 1: the broad phase scans the nodes in that many ranges on numba's threads
        (:func:`~labquake.solver.contact._kernels.broad_phase_parallel`, the same list).
    scratch : list, optional
        The broad phase's output arrays kept from the last call (filled or replaced here):
        fresh ones cost their first touch, which on this VM's threads took as long as the
        threaded scan itself (52 against 85 ms at the S45).  Nothing returned refers to them.
        Not used when ``candidate_capacity`` is given (the overflow path stays testable);
        sized at twice the list found (an overflow grows it, as above).
    drop_gap : float, optional
        Leave out the lost cohesive contacts (broken bonds and pairs never bonded) whose
        node is farther than this from its partner's polygon, where the partner is convex
        and rigid (``convex``, one flag per body, :func:`~labquake.solver.contact._kernels.
        convex_rigid_bodies`; the distance bounded below by :func:`~labquake.solver.
        contact._kernels.separation_bound`).  Such a contact carries no force and keeps no
        state the law uses again (a lost contact that touches starts as a fresh one does:
        D = 1, its slip offset reset to its tangential gap; only the gap's round-off
        differs, counted from 0 instead of from its old value), so it may leave the list
        early, as it would once out of the broad phase's reach.  With ``drop_gap`` at
        least twice the largest displacement of any point until the next rebuild, none
        of them can touch before it (the caller checks that, see
        :class:`~labquake.solver.integration.dynamics.Simulation`).

    Returns
    -------
    ContactHistory, RebuildReport
    """
    nb = model.n_bodies
    reuse = scratch is not None and not candidate_capacity
    if reuse and scratch:
        cap = scratch[0].shape[0]  # sized from the last list: an overflow grows it
    else:
        cap = candidate_capacity or max(hist.capacity, 4 * model.node_body.size)
    reallocations = 0
    cell = max(margin, BROAD_CELL * model.grain_size)
    check_search_box(vert_pos, model, margin, cell)
    while True:
        if reuse and scratch and scratch[0].shape[0] >= cap:
            out_node, out_body, out_seg, out_t, out_shift = scratch
        else:
            out_node = np.empty(cap, np.int64)
            out_body = np.empty(cap, np.int64)
            out_seg = np.empty(cap, np.int64)
            out_t = np.empty(cap)
            out_shift = np.empty(cap)  # (every pair found gets its shift)
            if reuse:
                scratch[:] = [out_node, out_body, out_seg, out_t, out_shift]
        args = (
            node_pos, model.node_body, vert_pos, model.seg_a, model.seg_b, model.seg_body,
            margin, cell, out_node, out_body, out_seg, out_t,
            out_shift, float(model.period),
        )  # fmt: skip
        found = broad_phase_parallel(*args, n_jobs) if n_jobs > 1 else broad_phase(*args)
        if found <= cap:
            break
        cap = int(1.5 * found) + 16
        reallocations += 1
    if reuse and cap > 3 * found + 64:
        # kept for the next rebuild at twice this list (the first build's guess, four
        # pairs per node, is thrice what a bonded assembly needs): touched then, once
        size = 2 * found + 64
        scratch[:] = [np.empty(size, np.int64), np.empty(size, np.int64),
                      np.empty(size, np.int64), np.empty(size), np.empty(size)]  # fmt: skip
    out_node, out_body, out_seg = out_node[:found], out_body[:found], out_seg[:found]
    out_shift = out_shift[:found]
    keys = out_node * nb + out_body
    # the broad phase writes the pairs sorted by key (nodes in order, each node's partners
    # by body): checked, not assumed
    if found > 1 and not np.all(keys[1:] > keys[:-1]):
        order = np.argsort(keys, kind="stable")
        keys, out_node, out_body, out_seg, out_shift = (
            keys[order],
            out_node[order],
            out_body[order],
            out_seg[order],
            out_shift[order],
        )
    if spare is not None and spare is not hist and spare.capacity >= found:
        new = spare
    else:
        new = ContactHistory.empty(max(int(1.25 * found) + 16, hist.capacity))
    if new.capacity < found:
        raise AssertionError("contact capacity below the number of pairs")
    old_keys = hist.keys(nb)
    match = match_sorted(keys, old_keys)
    kept = match >= 0
    src = match[kept]
    new.n = found
    for f in fields(ContactHistory):
        if f.name == "n":
            continue
        take_matched(getattr(new, f.name)[:found], getattr(hist, f.name)[: hist.n], match)
    kinds = np.array([KIND_GRAIN, KIND_CONTINUUM, KIND_MEMBRANE, KIND_PLATE], np.int64)
    if initial:
        bond_tol = 1e-9 * model.grain_size if bond_tolerance is None else bond_tolerance
    else:
        bond_tol = -1.0  # no bonds after the start
    n_fresh = init_fresh_contacts(
        match, out_node, out_body, out_seg, out_shift, node_pos, vert_pos, model.seg_a,
        model.seg_b, model.node_weight, model.node_body, model.body_kind, kinds, d_lim,
        float(bond_tol), float(cohesive_share), new.node, new.body, new.seg, new.shift, new.t,
        new.dn, new.dt, new.pn, new.pt, new.slip, new.dmax, new.law, new.w, new.damage,
        new.lost, new.bonded,
    )  # fmt: skip
    if drop_gap is not None and convex is None:
        raise ValueError(
            f"drop_gap is {drop_gap!r} and convex is None; expected one convexity flag per "
            "body with a drop gap (convex_rigid_bodies)"
        )
    dropped = 0
    dropped_arrays = ()
    n_found = found
    if drop_gap is not None and found:
        # the distance bound only for the lost cohesive contacts on convex partners
        # (a fifth of the list), then the list compacted in place, one pass per field
        lost = np.flatnonzero((new.lost[:found] == 1) & (new.law[:found] == LAW_CZM)
                              & convex[new.body[:found]])  # fmt: skip
        gap = separation_bound(node_pos, vert_pos, model.seg_a, model.seg_b, model.seg_next,
                               model.seg_prev, new.node[lost], new.seg[lost],
                               new.shift[lost], lost.size)  # fmt: skip
        drop = lost[gap > drop_gap]
        dropped = int(drop.size)
        if dropped:
            dropped_arrays = (new.node[drop], new.seg[drop], new.shift[drop])
            out = np.zeros(found, bool)
            out[drop] = True
            stay = np.flatnonzero(~out)
            for f in fields(ContactHistory):
                if f.name != "n":
                    compact(getattr(new, f.name), stay)
            keys = keys[stay]
            found = stay.size
            new.n = found
    # a live contact the broad phase no longer sees (a cohesive node beyond a corner, a
    # deep impact) is kept, never dropped; it leaves the list once lost
    gone = np.ones(hist.n, bool)
    gone[src] = False
    keep = np.flatnonzero(gone & live_contacts(hist))
    if keep.size:
        total = found + keep.size
        merged = ContactHistory.empty(max(int(1.25 * total) + 16, new.capacity))
        all_keys = np.concatenate([keys, old_keys[keep]])
        order = np.argsort(all_keys, kind="stable")
        for f in fields(ContactHistory):
            if f.name == "n":
                continue
            both = np.concatenate([getattr(new, f.name)[:found], getattr(hist, f.name)[keep]])
            getattr(merged, f.name)[:total] = both[order]
        merged.n = total
        new = merged
    report = RebuildReport(
        found=n_found,
        new=int(n_fresh),
        retained=int(keep.size),
        reallocations=reallocations,
        dropped_lost=dropped,
        dropped=dropped_arrays,
    )
    return new, report
