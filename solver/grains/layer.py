"""The discrete layer along a fault: grains tessellated in the fault's own frame.

Physics reference: Section III and Figure 7 of the seed paper: "in the first 200 µm of the
sub-surface of each half-sample [...] the numerical representation is switched to a
discrete one".  The layer is a band of length L (along the fault) and thickness T (across
it), tessellated as the rectangle ``[0, L] x [0, T]`` (so its straight sides are exact in
the fault frame, whatever the fault's angle), then rotated by the fault angle and placed.
In the fault frame the fault plane is ``y = 0``; a layer lies below it (``[0, L] x [-T, 0]``,
the lower half-sample's) or above it (``[0, L] x [0, T]``).  Its far side, ``y = -T`` or
``y = T``, is the *frontier* the continuum is tied to; the mesh of the continuum is built
on the same line, so tessellation and mesh share it exactly (to the round-off of one
rotation).

The fault side of a layer is, by default, not cut straight: "the discrete surfaces to be
put into contact are nominally flat, but are made rough by the presence of the irregular
grains" (Section III, Figure 6E).  ``surface="grains"`` tessellates a deeper band
``[0, L] x [0, T + 2d]`` and keeps the cells whose centroid lies below ``T``, so the
surface is made of whole Voronoi edges (peak-to-valley about one grain, macroscopically
flat at ``T``); the two cells at the band's ends are cut at ``T`` (their new vertex is also
inserted in the neighbour across the cut edge, so the assembly stays conformal) and the
end faces therefore reach exactly the fault plane, where the continuum's wedges meet
them.  ``surface="flat"`` clips the band at ``T`` (a polished sawcut, no interlocking:
broken contacts then slide at P_res whatever the normal stress).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ..model import Model, build_model, transform_model
from .tessellation import Tessellation, _merge_slivers, generate_tessellation

__all__ = ["fault_frame", "grain_layer", "layer_tessellation", "surface_envelope"]

SURFACES = ("grains", "flat")


def fault_frame(angle_deg: float, origin=(0.0, 0.0)):
    """Unit tangent, unit normal (tangent turned +90°) and origin of a fault frame."""
    a = np.radians(angle_deg)
    t = np.array([np.cos(a), np.sin(a)])
    return t, np.array([-t[1], t[0]]), np.asarray(origin, float)


def layer_tessellation(
    length: float,
    thickness: float,
    grain_size: float,
    seed: int = 0,
    *,
    surface: str = "grains",
    lloyd_iterations: int = 10,
    periodic: bool = False,
) -> Tessellation:
    """Conformal cells of a band ``[0, L] x [0, T]`` whose side ``y = T`` is the fault
    surface: straight (``"flat"``) or made of whole grain edges (``"grains"``).

    The returned tessellation has ``width = L`` and ``height = T`` (so its mean cell size
    is still d); with ``"grains"`` its cells reach above and below ``y = T`` by about half
    a grain, except at ``x = 0`` and ``x = L`` where the end faces stop exactly at ``T``.
    ``periodic``: the band is periodic along x with period L (a band without ends, see
    :func:`~labquake.solver.grains.tessellation.generate_tessellation`); nothing is cut.
    """
    if surface not in SURFACES:
        raise ValueError(f"surface is {surface!r}; expected one of {SURFACES}")
    if surface == "flat":
        return generate_tessellation(length, thickness, grain_size, seed,
                                     lloyd_iterations=lloyd_iterations,
                                     periodic=periodic)  # fmt: skip
    d = grain_size
    full = generate_tessellation(length, thickness + 2.0 * d, d, seed,
                                 lloyd_iterations=lloyd_iterations,
                                 periodic=periodic)  # fmt: skip
    _, centroid, _ = full.properties()
    if periodic:
        keep = np.flatnonzero(centroid[:, 1] < thickness)
        cells = [full.indices[full.offsets[c] : full.offsets[c + 1]] for c in keep]
        used = np.unique(np.concatenate(cells))
        remap = np.full(full.vertices.shape[0], -1, dtype=np.int64)
        remap[used] = np.arange(used.size)
        return Tessellation(
            vertices=full.vertices[used],
            offsets=np.cumsum([0] + [len(c) for c in cells]).astype(np.int64),
            indices=remap[np.concatenate(cells)].astype(np.int64),
            width=float(length),
            height=float(thickness),
            periodic=True,
        )
    verts = [tuple(v) for v in full.vertices]
    cells = [list(map(int, full.indices[a:b]))
             for a, b in zip(full.offsets[:-1], full.offsets[1:], strict=True)]  # fmt: skip
    keep = centroid[:, 1] < thickness
    owner = {}
    for c, cell in enumerate(cells):
        for a, b in zip(cell, cell[1:] + cell[:1], strict=True):
            owner[(a, b)] = c
    # the surface's first and last grain are cut flat at T, so that the end faces meet the
    # fault plane exactly: every cell touching an end line or centred within a grain of it
    vx = full.vertices[:, 0]
    window = [c for c, cell in enumerate(cells)
              if (vx[cell] == 0.0).any() or (vx[cell] == length).any()
              or min(centroid[c, 0], length - centroid[c, 0]) < d]  # fmt: skip
    keep[window] = True  # before any cut: the cut points go into every neighbour that stays
    for c in window:
        cells[c] = _cut_below(cells[c], thickness, verts, cells, owner, keep)
        keep[c] = len(cells[c]) >= 3
    kept = [cells[c] for c in np.flatnonzero(keep)]
    vertices = np.array(verts)
    # cut cells too small to be grains join their neighbour across their longest edge
    kept = _merge_slivers(vertices, kept, 0.1 * d * d)
    used = np.unique(np.concatenate(kept))
    remap = np.full(vertices.shape[0], -1, dtype=np.int64)
    remap[used] = np.arange(used.size)
    offsets = np.cumsum([0] + [len(c) for c in kept]).astype(np.int64)
    return Tessellation(
        vertices=vertices[used],
        offsets=offsets,
        indices=remap[np.concatenate(kept)].astype(np.int64),
        width=float(length),
        height=float(thickness),
    )


def _cut_below(cell, y_cut, verts, cells, owner, keep):
    """The convex ``cell`` cut to ``y <= y_cut``; the cut points are added to ``verts`` and
    inserted into the kept neighbours across the cut edges (conformity)."""
    out = []
    n = len(cell)
    for i in range(n):
        a, b = cell[i], cell[(i + 1) % n]
        ya, yb = verts[a][1], verts[b][1]
        if ya <= y_cut:
            out.append(a)
        if (ya - y_cut) * (yb - y_cut) < 0.0:
            s = (y_cut - ya) / (yb - ya)
            verts.append((verts[a][0] + s * (verts[b][0] - verts[a][0]), y_cut))
            p = len(verts) - 1
            out.append(p)
            j = owner.get((b, a))
            if j is not None and keep[j]:
                nb = cells[j]
                k = nb.index(b)
                cells[j] = [*nb[: k + 1], p, *nb[k + 1 :]]
    return out


def surface_envelope(tess: Tessellation, x) -> np.ndarray:
    """Height of a layer's fault surface (its highest point) above each abscissa ``x``.

    The surface is the upper envelope of the cells' edges (an overhang counts by its top);
    ``x`` outside ``[0, L]`` gives NaN (periodic: ``x`` is taken modulo L, and the cells
    at the seam count at both ends).
    """
    x = np.asarray(x, float)
    if tess.periodic:
        xs = np.mod(x, tess.width)
        flat = replace(tess, periodic=False)
        images = [surface_envelope(flat, xs + k * tess.width) for k in (-1, 0, 1)]
        return np.fmax(np.fmax(images[0], images[1]), images[2])
    v = tess.vertices
    nxt = np.concatenate([tess.indices[1:], tess.indices[:1]])
    last = tess.offsets[1:] - 1
    nxt[last] = tess.indices[tess.offsets[:-1]]
    a, b = v[tess.indices], v[nxt]
    high = np.maximum(a[:, 1], b[:, 1]) > tess.height - 2.0 * np.sqrt(
        tess.width * tess.height / tess.n_cells
    )
    a, b = a[high], b[high]
    x0, x1 = np.minimum(a[:, 0], b[:, 0]), np.maximum(a[:, 0], b[:, 0])
    out = np.full(x.shape, np.nan)
    for lo in range(0, x.size, 512):
        xs = x[lo : lo + 512, None]
        inside = (xs >= x0) & (xs <= x1)
        dx = b[:, 0] - a[:, 0]
        s = np.where(dx != 0, (xs - a[:, 0]) / np.where(dx != 0, dx, 1.0), 0.0)
        y = np.where(dx != 0, a[:, 1] + s * (b[:, 1] - a[:, 1]), np.maximum(a[:, 1], b[:, 1]))
        y = np.where(inside, y, -np.inf)
        m = y.max(axis=1)
        out[lo : lo + 512] = np.where(np.isfinite(m), m, np.nan)
    return out


def grain_layer(
    length: float,
    thickness: float,
    grain_size: float,
    density: float,
    *,
    angle_deg: float = 0.0,
    origin=(0.0, 0.0),
    side: str = "below",
    seed: int = 0,
    lloyd_iterations: int = 10,
    surface: str = "flat",
    tessellation: Tessellation | None = None,
) -> Model:
    """Bonded grains filling a band along a fault, without plates.

    Parameters
    ----------
    length, thickness : float
        Band size L along and T across the fault [m].
    grain_size : float
        Mean grain size d [m].
    density : float
        Grain density [kg/m^3].
    angle_deg : float
        Angle of the fault (the band's length) from the x axis [deg].
    origin : array_like of shape (2,)
        World position of the fault-frame origin, the start of the fault plane [m].
    side : {"below", "above"}
        Which side of the fault plane the band fills (below: towards the fault frame's
        -y, i.e. the tangent turned -90°).
    seed : int
        Tessellation seed.
    surface : {"flat", "grains"}
        The fault side (see :func:`layer_tessellation`).
    tessellation : Tessellation, optional
        A ready :func:`layer_tessellation` of the band (then ``seed``, ``surface`` and
        ``lloyd_iterations`` are not used).

    Returns
    -------
    Model
        Grains only (``n_grains`` bodies); the frontier is the line at ``∓T`` from the
        fault plane.
    """
    if side not in ("below", "above"):
        raise ValueError(f"side is {side!r}; expected 'below' or 'above'")
    if tessellation is None:
        tess = layer_tessellation(length, thickness, grain_size, seed, surface=surface,
                                  lloyd_iterations=lloyd_iterations)  # fmt: skip
    else:
        tess = tessellation
    model = build_model(tess, density, plates=False)
    if side == "below":
        model.body_q[:, 1] -= thickness
    return transform_model(model, angle_deg, origin)
