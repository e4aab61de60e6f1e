"""CUDA kernels of the finite elements: the CPU kernel's per-element update on one thread
per triangle, and a gather per point in element order instead of atomic float additions.

Each thread runs :func:`~labquake.solver.continuum._kernels.element_update` (the function
:func:`~labquake.solver.continuum._kernels.fem_forces` calls) and writes its energy and the
terms its three corners subtract into a record row; each point then subtracts the terms of
its elements in element order (a static incidence, :func:`point_incidence`).  The forces are
so the CPU kernel's bits under numba's CUDA simulator (on a device, up to the compiler's
fused multiply-adds and, in the co-rotational elements, libdevice's ``atan2``, ``cos`` and
``sin``, which may differ from the C library's by an ulp).  The strain energy is summed by
blocks of ``STRAIN_BLOCK`` elements, then the blocks in order: the same on every run,
within rounding (≈ 1e-15 relative) of the CPU's element-by-element sum.
"""

from __future__ import annotations

import numpy as np
from numba import cuda

from ..contact._cuda_kernels import THREADS, _blocks, _host
from ..contact._kernels import STRAIN_BLOCK
from ._kernels import element_update

__all__ = ["PointIncidence", "fem_forces_device", "point_incidence"]

# record columns: 0 the strain energy, then per corner k the elastic x, y and damping x, y
# terms at 1 + 4 k, 13 whether the element is damped
REC_FEM = 14


@cuda.jit
def _update_elements(tri, dndx, area, lam, mu, beta, corot, point_q, point_v, n_tri, rec):
    e = cuda.grid(1)
    if e >= n_tri:
        return
    (
        _, _, _, w, damped,
        e0x, e0y, d0x, d0y, e1x, e1y, d1x, d1y, e2x, e2y, d2x, d2y,
    ) = element_update(
        e, _host(tri), _host(dndx), _host(area), _host(lam), _host(mu), _host(beta), corot,
        _host(point_q), _host(point_v),
    )  # fmt: skip
    rec[e, 0] = w
    rec[e, 1] = e0x
    rec[e, 2] = e0y
    rec[e, 3] = d0x
    rec[e, 4] = d0y
    rec[e, 5] = e1x
    rec[e, 6] = e1y
    rec[e, 7] = d1x
    rec[e, 8] = d1y
    rec[e, 9] = e2x
    rec[e, 10] = e2y
    rec[e, 11] = d2x
    rec[e, 12] = d2y
    rec[e, 13] = 1.0 if damped else 0.0


@cuda.jit
def _gather_points(halt, pel_ptr, pel_el, pel_corner, rec, n_points, force_el, force_damp):
    """Each point subtracts its elements' terms, element by element (the CPU's order);
    nothing once ``halt[0]`` is set (:func:`~labquake.solver.contact._cuda_kernels.
    running`)."""
    p = cuda.grid(1)
    if p >= n_points or halt[0] != 0.0:
        return
    s0 = force_el[p, 0]
    s1 = force_el[p, 1]
    t0 = force_damp[p, 0]
    t1 = force_damp[p, 1]
    for k in range(pel_ptr[p], pel_ptr[p + 1]):
        e = pel_el[k]
        col = 1 + 4 * pel_corner[k]
        s0 -= rec[e, col]
        s1 -= rec[e, col + 1]
        if rec[e, 13] != 0.0:
            t0 -= rec[e, col + 2]
            t1 -= rec[e, col + 3]
    force_el[p, 0] = s0
    force_el[p, 1] = s1
    force_damp[p, 0] = t0
    force_damp[p, 1] = t1


@cuda.jit
def _energy_blocks(rec, n_tri, blk):
    k = cuda.grid(1)
    e0 = k * STRAIN_BLOCK
    if e0 < n_tri:
        s = 0.0
        for e in range(e0, min(e0 + STRAIN_BLOCK, n_tri)):
            s += rec[e, 0]
        blk[k] = s


@cuda.jit
def _sum_blocks(blk, n_blocks, out):
    if cuda.grid(1) == 0:
        s = 0.0
        for k in range(n_blocks):
            s += blk[k]
        out[0] = s


class PointIncidence:
    """The elements of each point, in element order: CSR ``ptr`` by point of element
    ``el`` and corner ``corner`` (fixed for a mesh)."""

    def __init__(self, ptr, el, corner):
        self.ptr = ptr
        self.el = el
        self.corner = corner


def point_incidence(tri, n_points: int) -> PointIncidence:
    tri = np.asarray(tri, np.int64)
    flat = tri.reshape(-1)
    order = np.argsort(flat, kind="stable")  # element order within a point
    ptr = np.zeros(n_points + 1, np.int64)
    np.cumsum(np.bincount(flat, minlength=n_points), out=ptr[1:])
    return PointIncidence(ptr, (order // 3).astype(np.int64), (order % 3).astype(np.int64))


def fem_forces_device(
    tri, dndx, area, lam, mu, beta, corot, point_q, point_v, force_el, force_damp,
    incidence=None,
):  # fmt: skip
    """:func:`~labquake.solver.continuum._kernels.fem_forces` on the CUDA device: the same
    arguments (host arrays are copied there, and the forces back), accumulated into the
    forces, returning the strain energy [J/m]."""
    n_tri = tri.shape[0]
    n_points = point_q.shape[0]
    if incidence is None:
        incidence = point_incidence(tri, n_points)
    d = [cuda.to_device(np.ascontiguousarray(a)) for a in (tri, dndx, area, lam, mu, beta)]
    d_q = cuda.to_device(point_q)
    d_v = cuda.to_device(point_v)
    d_el = cuda.to_device(force_el)
    d_damp = cuda.to_device(force_damp)
    rec = cuda.device_array((max(n_tri, 1), REC_FEM), np.float64)
    _update_elements[_blocks(n_tri), THREADS](*d, bool(corot), d_q, d_v, n_tri, rec)
    _gather_points[_blocks(n_points), THREADS](
        cuda.to_device(np.zeros(1)), cuda.to_device(incidence.ptr), cuda.to_device(incidence.el),
        cuda.to_device(incidence.corner), rec, n_points, d_el, d_damp,
    )  # fmt: skip
    n_blocks = (n_tri + STRAIN_BLOCK - 1) // STRAIN_BLOCK
    blk = cuda.to_device(np.zeros(max(n_blocks, 1)))
    out = cuda.to_device(np.zeros(1))
    _energy_blocks[_blocks(n_blocks), THREADS](rec, n_tri, blk)
    _sum_blocks[1, 1](blk, n_blocks, out)
    force_el[...] = d_el.copy_to_host()
    force_damp[...] = d_damp.copy_to_host()
    return float(out.copy_to_host()[0])
