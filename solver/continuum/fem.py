"""Elastic continua in the model: meshes become deformable points, triangles and a contour.

Physics reference: Section III of the seed paper (Figure 7, Table 2): each half-sample is an
elastic continuum of marble (E = 70 GPa, ν = 0.29, ρ = 2700 kg/m^3, plane strain) and the
loading blocks are elastic too.  :func:`add_continuum` appends a :class:`~.mesh.Mesh` to a
:class:`~labquake.solver.model.Model`: every mesh node becomes a deformable point with the
lumped mass ρA/3 of each triangle around it; the triangles carry precomputed reference
gradients, areas and plane-strain Lamé constants for the force kernel
(:mod:`._kernels`); the boundary loop becomes the body's contour, counter-clockwise (outward
normal on the right, like a grain), whose segments are deformable (their vertices follow
the points) and carry contact nodes at their Gauss points, so the contact machinery of the
grains works on it unchanged: the grain layer is tied to the frontier and gouge or another
continuum touches any face.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..model import GAUSS, KIND_CONTINUUM, Model
from . import _kernels as K
from .mesh import Mesh

__all__ = [
    "ContinuumPart",
    "ElasticMaterial",
    "add_continuum",
    "element_strain",
    "element_stress",
    "nodal_strain",
    "nodal_stress",
    "shape_gradients",
]


@dataclass(frozen=True)
class ElasticMaterial:
    """Isotropic linear elasticity in plane strain (SI units).

    Attributes
    ----------
    youngs_modulus : float
        E [Pa].
    poisson_ratio : float
        ν [1], -1 < ν < 0.5.
    density : float
        ρ [kg/m^3].
    """

    youngs_modulus: float
    poisson_ratio: float
    density: float

    def __post_init__(self):
        for name in ("youngs_modulus", "density"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"material {name} is {v!r}; expected a positive number")
        nu = self.poisson_ratio
        if not (np.isfinite(nu) and -1.0 < nu < 0.5):
            raise ValueError(f"material poisson_ratio is {nu!r}; expected -1 < nu < 0.5")

    @property
    def shear_modulus(self) -> float:
        """μ = E / (2 (1 + ν)) [Pa]."""
        return self.youngs_modulus / (2.0 * (1.0 + self.poisson_ratio))

    @property
    def lame_lambda(self) -> float:
        """λ = E ν / ((1 + ν)(1 − 2ν)) [Pa] (plane strain uses the 3-D λ)."""
        e, nu = self.youngs_modulus, self.poisson_ratio
        return e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))

    @property
    def p_wave_speed(self) -> float:
        """Plane-strain P-wave speed sqrt((λ + 2μ) / ρ) [m/s]."""
        return float(np.sqrt((self.lame_lambda + 2.0 * self.shear_modulus) / self.density))

    @property
    def s_wave_speed(self) -> float:
        """S-wave speed sqrt(μ / ρ) [m/s]."""
        return float(np.sqrt(self.shear_modulus / self.density))


@dataclass(frozen=True)
class ContinuumPart:
    """Where a continuum sits in a :class:`Model`.

    Attributes
    ----------
    body : int
        Its body id (kind ``KIND_CONTINUUM``; no rigid degrees of freedom).
    points : ndarray of int64, shape (n_mesh_nodes,)
        Point id of every mesh node.
    triangles : slice
        Its rows of ``model.tri``.
    segments : ndarray of int64
        Contour segments, in the mesh's boundary order (counter-clockwise).
    frontier_segments : ndarray of int64
        The segments along the mesh's frontier edge, in order.
    frontier_points : ndarray of int64
        Point ids along the frontier, in order (``len(frontier_segments) + 1``).
    material : ElasticMaterial
        Its material (the first one where ``element_material`` gave several).
    periodic_pairs : ndarray of int64, shape (n_pairs, 2)
        A periodic mesh's side nodes as point ids (left, right image); empty otherwise.
    """

    body: int
    points: np.ndarray
    triangles: slice
    segments: np.ndarray
    frontier_segments: np.ndarray
    frontier_points: np.ndarray
    material: ElasticMaterial
    periodic_pairs: np.ndarray = None  # (n, 2) point ids (left, right image), periodic mesh


def shape_gradients(nodes, triangles):
    """Reference gradients of the linear shape functions and areas of triangles.

    Returns
    -------
    dndx : ndarray of shape (n_tri, 3, 2)
        ∇N_i of the three corners [1/m].
    area : ndarray of shape (n_tri,)
        Areas [m^2] (positive: triangles must be counter-clockwise).
    """
    p = np.asarray(nodes, float)[np.asarray(triangles)]
    x, y = p[..., 0], p[..., 1]
    two_a = (x[:, 1] - x[:, 0]) * (y[:, 2] - y[:, 0]) - (x[:, 2] - x[:, 0]) * (y[:, 1] - y[:, 0])
    if np.any(two_a <= 0):
        bad = int(np.argmin(two_a))
        raise ValueError(
            f"triangle {bad} has area {0.5 * two_a[bad]:.3g} m^2; expected counter-clockwise "
            "triangles of positive area"
        )
    dndx = np.empty((p.shape[0], 3, 2))
    for i in range(3):
        j, k = (i + 1) % 3, (i + 2) % 3
        dndx[:, i, 0] = (y[:, j] - y[:, k]) / two_a
        dndx[:, i, 1] = (x[:, k] - x[:, j]) / two_a
    return dndx, 0.5 * two_a


def add_continuum(
    model: Model,
    mesh: Mesh,
    material: ElasticMaterial,
    *,
    rayleigh_beta: float = 0.0,
    corotational: bool = False,
    contact_nodes: bool = True,
    element_material: np.ndarray | None = None,
) -> tuple[Model, ContinuumPart]:
    """A copy of ``model`` with an elastic continuum on ``mesh``.

    Parameters
    ----------
    model : Model
    mesh : Mesh
        Triangles counter-clockwise, boundary loop counter-clockwise.
    material : ElasticMaterial or sequence of ElasticMaterial
        One material, or several with ``element_material`` (e.g. a sample and its loading
        block in one mesh).
    rayleigh_beta : float
        Stiffness-proportional damping coefficient β [s] (C = β K; 0: none).  A mode of
        angular frequency ω is damped at the ratio β ω / 2.
    corotational : bool
        Co-rotational (finite-rotation) kinematics; one choice for the whole model.
    contact_nodes : bool
        Put contact nodes on the contour (needed for its contacts with grains or other
        continua to be two-sided); the contour's segments exist either way.
    element_material : ndarray of int, shape (n_triangles,), optional
        Index into ``material`` (a sequence) of each triangle's material.

    A periodic mesh (``mesh.periodic_pairs``) gets no contour on its two paired sides:
    they are inside the periodic body, so its contour is open chains (the others).

    Returns
    -------
    Model, ContinuumPart
    """
    if not (np.isfinite(rayleigh_beta) and rayleigh_beta >= 0):
        raise ValueError(f"rayleigh_beta is {rayleigh_beta!r}; expected >= 0 [s]")
    m = model
    if m.tri.shape[0] and bool(m.corotational) != bool(corotational):
        raise ValueError(
            f"corotational is {corotational!r} but the model's elements are "
            f"{'co-rotational' if m.corotational else 'small-strain'}; expected one kind"
        )
    dndx, area = shape_gradients(mesh.nodes, mesh.triangles)
    n_nodes = mesh.n_nodes
    if element_material is None:
        materials, which = [material], np.zeros(mesh.n_triangles, np.int64)
    else:
        materials, which = list(material), np.asarray(element_material, np.int64)
        if which.shape != (mesh.n_triangles,) or which.min() < 0 or which.max() >= len(
                materials):  # fmt: skip
            raise ValueError(
                f"element_material has shape {which.shape} and values {which.min()}.."
                f"{which.max()}; expected one index per triangle ({mesh.n_triangles}) "
                f"into the {len(materials)} materials"
            )
    material = materials[0]
    rho = np.array([mm.density for mm in materials])[which]
    tri_lam = np.array([mm.lame_lambda for mm in materials])[which]
    tri_mu = np.array([mm.shear_modulus for mm in materials])[which]
    lumped = np.zeros(n_nodes)
    np.add.at(lumped, mesh.triangles.ravel(), np.repeat(rho * area / 3.0, 3))
    if np.any(lumped <= 0):
        raise ValueError(f"{int(np.sum(lumped <= 0))} mesh nodes belong to no triangle")
    nb, nv, ns, npt, ntri = m.n_bodies, m.vert_body.size, m.seg_a.size, m.n_points, m.tri.shape[0]
    body = nb
    points = npt + np.arange(n_nodes, dtype=np.int64)
    loop = mesh.boundary
    n_loop = loop.size
    verts = nv + np.arange(n_loop, dtype=np.int64)
    # contour edges k (loop[k] -> loop[k + 1]); a periodic mesh drops its paired sides
    pairs = mesh.periodic_pairs
    edge_keep = np.ones(n_loop, bool)
    if pairs.size:
        nxt = np.roll(loop, -1)
        for side in (pairs[:, 0], pairs[:, 1]):
            edge_keep &= ~(np.isin(loop, side) & np.isin(nxt, side))
    kept = np.flatnonzero(edge_keep)
    edge_seg = np.full(n_loop, -1, np.int64)
    edge_seg[kept] = ns + np.arange(kept.size, dtype=np.int64)
    segs = edge_seg[kept]
    seg_a = verts[kept]
    seg_b = verts[(kept + 1) % n_loop]
    seg_next = edge_seg[(kept + 1) % n_loop]
    seg_prev = edge_seg[(kept - 1) % n_loop]
    bpos = mesh.nodes[loop]
    length = np.linalg.norm(np.roll(bpos, -1, axis=0) - bpos, axis=1)[kept]
    n_loop_seg = kept.size
    if contact_nodes:
        node_seg = np.repeat(segs, 2)
        node_xi = np.tile(GAUSS, n_loop_seg)
        node_w = np.repeat(0.5 * length, 2)
    else:
        node_seg = np.zeros(0, np.int64)
        node_xi = np.zeros(0)
        node_w = np.zeros(0)
    # frontier: the loop starts at the frontier's first node (Mesh contract)
    nf = mesh.frontier.size
    if nf:
        if not np.array_equal(loop[:nf], mesh.frontier):
            raise ValueError("mesh boundary loop must start with the frontier nodes")
        frontier_segments = edge_seg[: nf - 1]
        if np.any(frontier_segments < 0):
            raise ValueError("the frontier of a periodic mesh runs along a paired side")
    else:
        frontier_segments = np.zeros(0, np.int64)
    new = replace(
        m,
        body_q=np.vstack([m.body_q, [[*mesh.nodes.mean(axis=0), 0.0]]]),
        body_v=np.vstack([m.body_v, np.zeros((1, 3))]),
        body_invm=np.vstack([m.body_invm, np.zeros((1, 3))]),  # no rigid motion
        body_mass=np.concatenate([m.body_mass, [lumped.sum()]]),
        body_radius=np.concatenate([m.body_radius, [0.0]]),
        body_kind=np.concatenate([m.body_kind, [KIND_CONTINUUM]]).astype(np.uint8),
        vert_body=np.concatenate([m.vert_body, np.full(n_loop, body, np.int64)]),
        vert_local=np.vstack([m.vert_local, np.zeros((n_loop, 2))]),
        vert_point=np.concatenate([m.vert_point, points[loop]]),
        seg_a=np.concatenate([m.seg_a, seg_a]),
        seg_b=np.concatenate([m.seg_b, seg_b]),
        seg_body=np.concatenate([m.seg_body, np.full(n_loop_seg, body, np.int64)]),
        seg_next=np.concatenate([m.seg_next, seg_next]),
        seg_prev=np.concatenate([m.seg_prev, seg_prev]),
        node_body=np.concatenate([m.node_body, np.full(node_seg.size, body, np.int64)]),
        node_xi=np.concatenate([m.node_xi, node_xi]),
        node_weight=np.concatenate([m.node_weight, node_w]),
        node_seg=np.concatenate([m.node_seg, node_seg]).astype(np.int64),
        point_q=np.vstack([m.point_q, mesh.nodes]),
        point_v=np.vstack([m.point_v, np.zeros((n_nodes, 2))]),
        point_invm=np.concatenate([m.point_invm, 1.0 / lumped]),
        point_alpha=np.concatenate([m.point_alpha, np.zeros(n_nodes)]),
        point_dashpot=np.vstack([m.point_dashpot, np.zeros((n_nodes, 3))]),
        point_vref=np.vstack([m.point_vref, np.zeros((n_nodes, 2))]),
        point_vref_src=np.concatenate([m.point_vref_src, np.full(n_nodes, -1, np.int64)]),
        tri=np.vstack([m.tri, points[mesh.triangles]]).astype(np.int64),
        tri_dndx=np.concatenate([m.tri_dndx, dndx]),
        tri_area=np.concatenate([m.tri_area, area]),
        tri_lam=np.concatenate([m.tri_lam, tri_lam]),
        tri_mu=np.concatenate([m.tri_mu, tri_mu]),
        tri_beta=np.concatenate([m.tri_beta, np.full(area.size, float(rayleigh_beta))]),
        corotational=bool(corotational),
    )
    part = ContinuumPart(
        body=body,
        points=points,
        triangles=slice(ntri, ntri + area.size),
        segments=segs,
        frontier_segments=frontier_segments,
        frontier_points=points[mesh.frontier] if nf else np.zeros(0, np.int64),
        material=material,
        periodic_pairs=points[pairs] if pairs.size else np.zeros((0, 2), np.int64),
    )
    return new, part


def element_stress(model: Model, point_q=None) -> np.ndarray:
    """Cauchy stress (σxx, σyy, σxy) [Pa] of every triangle, shape (n_tri, 3)."""
    q = model.point_q if point_q is None else point_q
    out = np.zeros((model.tri.shape[0], 3))
    K.element_stress(model.tri, model.tri_dndx, model.tri_lam, model.tri_mu,
                     bool(model.corotational), q, out)  # fmt: skip
    return out


def element_strain(model: Model, point_q=None) -> np.ndarray:
    """Strain (εxx, εyy, εxy) [1] of every triangle, shape (n_tri, 3): sym(F) − I (small
    strain) or the Biot strain U − I turned to the current frame, R (U − I) Rᵀ
    (co-rotational), so that it is the strain the element's stress is computed from."""
    q = model.point_q if point_q is None else point_q
    f = np.einsum("eki,ekj->eij", q[model.tri], model.tri_dndx)
    if model.corotational:
        theta = np.arctan2(f[:, 1, 0] - f[:, 0, 1], f[:, 0, 0] + f[:, 1, 1])
        c, s = np.cos(theta), np.sin(theta)
        rot = np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)
        u = np.einsum("eji,ejk->eik", rot, f)  # R^T F
        eps = 0.5 * (u + u.transpose(0, 2, 1)) - np.eye(2)
        eps = np.einsum("eij,ejk,elk->eil", rot, eps, rot)
    else:
        eps = 0.5 * (f + f.transpose(0, 2, 1)) - np.eye(2)
    return np.stack([eps[:, 0, 0], eps[:, 1, 1], eps[:, 0, 1]], axis=1)


def _recover(model: Model, values: np.ndarray, points=None) -> np.ndarray:
    """Area-weighted mean of per-triangle values over the triangles around each point."""
    n = model.n_points
    w = np.zeros(n)
    acc = np.zeros((n, values.shape[1]))
    corners = model.tri.ravel()
    a3 = np.repeat(model.tri_area, 3)
    np.add.at(w, corners, a3)
    np.add.at(acc, corners, a3[:, None] * np.repeat(values, 3, axis=0))
    out = np.divide(acc, w[:, None], out=np.zeros_like(acc), where=w[:, None] > 0)
    return out if points is None else out[np.asarray(points)]


def nodal_strain(model: Model, points=None, point_q=None) -> np.ndarray:
    """Strain recovered at points like :func:`nodal_stress`, shape (n, 3) [1]."""
    return _recover(model, element_strain(model, point_q), points)


def nodal_stress(model: Model, points=None, point_q=None) -> np.ndarray:
    """Stress recovered at points: the area-weighted mean of the constant stress of the
    triangles around each point, shape (n, 3) (σxx, σyy, σxy) [Pa].

    Exact for a uniform stress; at a frontier point it averages the elements on the
    continuum side only (Eqs. 4-5 of the paper use it on the fault frontier).
    """
    return _recover(model, element_stress(model, point_q), points)
