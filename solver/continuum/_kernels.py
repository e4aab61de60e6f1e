r"""Numba kernels of the explicit plane-strain finite elements (linear triangles).

Only ``@njit(cache=True)`` functions live here; :mod:`labquake.solver.continuum.fem` builds
their arrays and :mod:`labquake.solver.integration.dynamics` calls them inside the time loop.

Each triangle e has corner points ``tri[e]`` (deformable points of the model), reference
shape-function gradients ``dndx[e, i] = \nabla_X N_i`` (constant), reference area
``area[e]`` and Lamé constants ``lam[e]``, ``mu[e]`` (plane strain).  With the current
corner positions :math:`x_i`, the deformation gradient is
:math:`F = \sum_i x_i \otimes \nabla_X N_i`.

* **Small strain**: :math:`\varepsilon = \mathrm{sym}(F) - I`,
  :math:`\sigma = \lambda\,\mathrm{tr}\,\varepsilon\, I + 2\mu\varepsilon`, nodal forces
  :math:`f_i = -A\,\sigma\,\nabla_X N_i`.
* **Co-rotational** (finite rotation): the polar rotation of F,
  :math:`R(\theta)` with :math:`\theta = \mathrm{atan2}(F_{21} - F_{12}, F_{11} + F_{22})`,
  makes :math:`U = R^T F` symmetric; :math:`\varepsilon = U - I` (Biot strain),
  :math:`\sigma` as above in the element frame, :math:`f_i = -A\,R\sigma\,\nabla_X N_i`.
  This is hyperelastic: for an isotropic law σ commutes with U, so the variation of R
  does no work and :math:`f = -\partial W / \partial x` with
  :math:`W = \tfrac12 A\,\sigma : \varepsilon` (the energy balance closes), and a rigid
  rotation of any size leaves the element stress-free.
* **Stiffness-proportional (Rayleigh) damping** β [s]: the same law on the strain rate,
  :math:`\dot\varepsilon = \mathrm{sym}(R^T \dot F)` (R = I for small strain),
  :math:`\sigma_d = \beta\,(\lambda\,\mathrm{tr}\,\dot\varepsilon\, I + 2\mu\dot\varepsilon)`,
  i.e. :math:`C = \beta K`.

The Cauchy stress reported for an element (:func:`element_stress`) is :math:`R\sigma R^T`
(small strain: σ), per unit reference area (the difference is of the order of the strain).
"""

import math

from numba import njit


@njit(cache=True, inline="always")
def _rotation(f00, f01, f10, f11, corot):
    if not corot:
        return 1.0, 0.0
    theta = math.atan2(f10 - f01, f00 + f11)
    return math.cos(theta), math.sin(theta)


@njit(cache=True, inline="always")
def _gradient(tri, dndx, e, field):
    """Sum over the corners of field_i (x) grad N_i: F of positions, dF/dt of velocities."""
    f00 = f01 = f10 = f11 = 0.0
    for k in range(3):
        p = tri[e, k]
        f00 += field[p, 0] * dndx[e, k, 0]
        f01 += field[p, 0] * dndx[e, k, 1]
        f10 += field[p, 1] * dndx[e, k, 0]
        f11 += field[p, 1] * dndx[e, k, 1]
    return f00, f01, f10, f11


@njit(cache=True, inline="always")
def element_update(e, tri, dndx, area, lam, mu, beta, corot, point_q, point_v):
    """Triangle ``e``'s strain energy and the forces it sends to its corners.

    The one per-element step of :func:`fem_forces` and of the CUDA kernel
    (:mod:`~labquake.solver.continuum._cuda_kernels`).  Returns ``(i0, i1, i2, w, damped,
    e0x, e0y, d0x, d0y, e1x, ..., d2y)``: the corner points, the strain energy [J/m],
    whether the element has Rayleigh damping, and for each corner the elastic (``e``) and
    damping (``d``) force terms that the corner *subtracts* [N/m] (f_i = -A P grad N_i).
    """
    i0 = tri[e, 0]
    i1 = tri[e, 1]
    i2 = tri[e, 2]
    f00, f01, f10, f11 = _gradient(tri, dndx, e, point_q)
    c, s = _rotation(f00, f01, f10, f11, corot)
    # U = R^T F (symmetric for the polar rotation; sym() keeps small strain exact)
    u00 = c * f00 + s * f10
    u01 = c * f01 + s * f11
    u10 = -s * f00 + c * f10
    u11 = -s * f01 + c * f11
    exx = u00 - 1.0
    eyy = u11 - 1.0
    exy = 0.5 * (u01 + u10)
    la = lam[e]
    m2 = 2.0 * mu[e]
    tr = exx + eyy
    sxx = la * tr + m2 * exx
    syy = la * tr + m2 * eyy
    sxy = m2 * exy
    a = area[e]
    w = 0.5 * a * (sxx * exx + syy * eyy + 2.0 * sxy * exy)
    # damping stress on sym(R^T dF/dt)
    b = beta[e]
    dxx = dyy = dxy = 0.0
    if b > 0.0:
        g00, g01, g10, g11 = _gradient(tri, dndx, e, point_v)
        r00 = c * g00 + s * g10
        r01 = c * g01 + s * g11
        r10 = -s * g00 + c * g10
        r11 = -s * g01 + c * g11
        rxy = 0.5 * (r01 + r10)
        rtr = r00 + r11
        dxx = b * (la * rtr + m2 * r00)
        dyy = b * (la * rtr + m2 * r11)
        dxy = b * m2 * rxy
    # P = R sigma (first Piola-Kirchhoff), f_i = -A P grad N_i
    p00 = c * sxx - s * sxy
    p01 = c * sxy - s * syy
    p10 = s * sxx + c * sxy
    p11 = s * sxy + c * syy
    q00 = c * dxx - s * dxy
    q01 = c * dxy - s * dyy
    q10 = s * dxx + c * dxy
    q11 = s * dxy + c * dyy
    # f_i = -A P grad N_i: the terms each corner subtracts (elastic x, y; damping x, y)
    g0x = dndx[e, 0, 0]
    g0y = dndx[e, 0, 1]
    g1x = dndx[e, 1, 0]
    g1y = dndx[e, 1, 1]
    g2x = dndx[e, 2, 0]
    g2y = dndx[e, 2, 1]
    return (
        i0, i1, i2, w, b > 0.0,
        a * (p00 * g0x + p01 * g0y), a * (p10 * g0x + p11 * g0y),
        a * (q00 * g0x + q01 * g0y), a * (q10 * g0x + q11 * g0y),
        a * (p00 * g1x + p01 * g1y), a * (p10 * g1x + p11 * g1y),
        a * (q00 * g1x + q01 * g1y), a * (q10 * g1x + q11 * g1y),
        a * (p00 * g2x + p01 * g2y), a * (p10 * g2x + p11 * g2y),
        a * (q00 * g2x + q01 * g2y), a * (q10 * g2x + q11 * g2y),
    )  # fmt: skip


@njit(cache=True)
def fem_forces(
    tri, dndx, area, lam, mu, beta, corot, point_q, point_v, force_el, force_damp
):  # fmt: skip
    """Add the elastic and Rayleigh-damping forces of every triangle to its corner points.

    Parameters
    ----------
    tri : ndarray of int64, shape (n_tri, 3)
        Corner points of every triangle.
    dndx : ndarray of shape (n_tri, 3, 2)
        Reference shape-function gradients [1/m].
    area, lam, mu, beta : ndarray of shape (n_tri,)
        Reference area [m^2], Lamé constants [Pa], Rayleigh stiffness coefficient [s].
    corot : bool
        Co-rotational (finite rotation) rather than small-strain kinematics.
    point_q, point_v : ndarray of shape (n_points, 2)
        Current positions [m] and velocities [m/s].
    force_el, force_damp : ndarray of shape (n_points, 2)
        Accumulated into (not zeroed): elastic and damping forces [N/m].

    Returns
    -------
    float
        Strain energy of the triangles [J/m].
    """
    energy = 0.0
    for e in range(tri.shape[0]):
        (
            i0, i1, i2, w, damped,
            e0x, e0y, d0x, d0y, e1x, e1y, d1x, d1y, e2x, e2y, d2x, d2y,
        ) = element_update(e, tri, dndx, area, lam, mu, beta, corot, point_q, point_v)  # fmt: skip
        energy += w
        force_el[i0, 0] -= e0x
        force_el[i0, 1] -= e0y
        if damped:
            force_damp[i0, 0] -= d0x
            force_damp[i0, 1] -= d0y
        force_el[i1, 0] -= e1x
        force_el[i1, 1] -= e1y
        if damped:
            force_damp[i1, 0] -= d1x
            force_damp[i1, 1] -= d1y
        force_el[i2, 0] -= e2x
        force_el[i2, 1] -= e2y
        if damped:
            force_damp[i2, 0] -= d2x
            force_damp[i2, 1] -= d2y
    return energy


@njit(cache=True, inline="always")
def triangle_stress(tri, dndx, lam, mu, corot, point_q, e):
    """Cauchy stress (σxx, σyy, σxy) [Pa] of triangle ``e``, tension positive."""
    f00, f01, f10, f11 = _gradient(tri, dndx, e, point_q)
    c, s = _rotation(f00, f01, f10, f11, corot)
    exx = c * f00 + s * f10 - 1.0
    eyy = -s * f01 + c * f11 - 1.0
    exy = 0.5 * (c * f01 + s * f11 - s * f00 + c * f10)
    tr = exx + eyy
    sxx = lam[e] * tr + 2.0 * mu[e] * exx
    syy = lam[e] * tr + 2.0 * mu[e] * eyy
    sxy = 2.0 * mu[e] * exy
    # R sigma R^T
    return (
        c * c * sxx - 2.0 * c * s * sxy + s * s * syy,
        s * s * sxx + 2.0 * c * s * sxy + c * c * syy,
        c * s * (sxx - syy) + (c * c - s * s) * sxy,
    )


@njit(cache=True)
def element_stress(tri, dndx, lam, mu, corot, point_q, out):
    """Cauchy stress (σxx, σyy, σxy) [Pa] of every triangle into ``out`` (n_tri, 3)."""
    for e in range(tri.shape[0]):
        out[e, 0], out[e, 1], out[e, 2] = triangle_stress(tri, dndx, lam, mu, corot, point_q, e)


@njit(cache=True)
def fem_row_sums(tri, dndx, area, lam, mu, beta, corot, point_q, point_invm, row, row_c):
    r"""Add the Gershgorin row sums of the mass-scaled stiffness :math:`M^{-1/2} K M^{-1/2}`
    (and of the Rayleigh damping β K) of every triangle to ``row`` / ``row_c``
    (n_points, 2).

    The element stiffness of a linear triangle is
    :math:`K_{ij}^{ab} = A(\lambda g_i^a g_j^b + \mu g_i^b g_j^a + \mu\,\delta_{ab}\,
    g_i \cdot g_j)` with :math:`g_i = R \nabla_X N_i` (the tangent of the co-rotational
    element up to its geometric stiffness, O(σ/E) of it); a prescribed point (inverse mass
    0) has no row and contributes nothing.
    """
    for e in range(tri.shape[0]):
        c, s = element_rotation(e, tri, dndx, corot, point_q)
        for i in range(3):
            pi = tri[e, i]
            if point_invm[pi] == 0.0:
                continue
            total0, total1 = corner_row_totals(e, i, c, s, tri, dndx, area, lam, mu,
                                               point_invm)  # fmt: skip
            row[pi, 0] += total0
            row_c[pi, 0] += beta[e] * total0
            row[pi, 1] += total1
            row_c[pi, 1] += beta[e] * total1


@njit(cache=True, inline="always")
def element_rotation(e, tri, dndx, corot, point_q):
    """cos and sin of element ``e``'s rotation (0 rad with ``corot`` False)."""
    f00, f01, f10, f11 = _gradient(tri, dndx, e, point_q)
    return _rotation(f00, f01, f10, f11, corot)


@njit(cache=True, inline="always")
def corner_row_totals(e, i, c, s, tri, dndx, area, lam, mu, point_invm):
    """The Gershgorin row sums of element ``e`` at its corner ``i`` along x and y (see
    :func:`fem_row_sums`), its rotation ``c``, ``s``."""
    a = area[e]
    la = lam[e]
    m = mu[e]
    pi = tri[e, i]
    gi0 = c * dndx[e, i, 0] - s * dndx[e, i, 1]
    gi1 = s * dndx[e, i, 0] + c * dndx[e, i, 1]
    total0 = 0.0
    total1 = 0.0
    for j in range(3):
        pj = tri[e, j]
        if point_invm[pj] == 0.0:
            continue
        gj0 = c * dndx[e, j, 0] - s * dndx[e, j, 1]
        gj1 = s * dndx[e, j, 0] + c * dndx[e, j, 1]
        dot = gi0 * gj0 + gi1 * gj1
        scale = math.sqrt(point_invm[pi] * point_invm[pj])
        for ai in range(2):
            gia = gi0 if ai == 0 else gi1
            gja = gj0 if ai == 0 else gj1
            for bj in range(2):
                gjb = gj0 if bj == 0 else gj1
                gib = gi0 if bj == 0 else gi1
                k_ab = la * gia * gjb + m * gib * gja
                if ai == bj:
                    k_ab += m * dot
                if ai == 0:
                    total0 += abs(a * k_ab) * scale
                else:
                    total1 += abs(a * k_ab) * scale
    return total0, total1


@njit(cache=True)
def absorbing_forces(
    point_alpha, point_dashpot, point_v, point_vref, point_vref_src, point_invm, force
):  # fmt: skip
    r"""Absorbing forces on the velocity relative to the imposed motion,
    :math:`f = -(\alpha\, m + C)(v - v_{ref})`: the absorbing layer's mass-proportional
    damping α [1/s] and the boundary dashpots :math:`C` = (Cxx, Cxy, Cyy) [N s/m per
    width], into ``force`` (n_points, 2) (overwritten where either is set; points of
    infinite mass are skipped).  :math:`v_{ref}` is the velocity of the point
    ``point_vref_src`` (a plate's point: the layer follows the plate whether it is driven
    or pressure-controlled) or, where that is -1, ``point_vref``."""
    for p in range(point_alpha.shape[0]):
        applies, fx, fy = absorbing_force(p, point_alpha, point_dashpot, point_v, point_vref,
                                          point_vref_src, point_invm)  # fmt: skip
        if applies:
            force[p, 0] = fx
            force[p, 1] = fy


@njit(cache=True, inline="always")
def absorbing_force(p, point_alpha, point_dashpot, point_v, point_vref, point_vref_src,
                    point_invm):  # fmt: skip
    """Point ``p`` of :func:`absorbing_forces`: whether it is absorbing, and its force
    (shared with the CUDA kernel)."""
    if point_invm[p] == 0.0:
        return False, 0.0, 0.0
    cxx = point_dashpot[p, 0]
    cxy = point_dashpot[p, 1]
    cyy = point_dashpot[p, 2]
    a = point_alpha[p]
    if a == 0.0 and cxx == 0.0 and cyy == 0.0:
        return False, 0.0, 0.0
    m = a / point_invm[p]
    src = point_vref_src[p]
    if src >= 0:
        vx = point_v[p, 0] - point_v[src, 0]
        vy = point_v[p, 1] - point_v[src, 1]
    else:
        vx = point_v[p, 0] - point_vref[p, 0]
        vy = point_v[p, 1] - point_vref[p, 1]
    return True, -(m + cxx) * vx - cxy * vy, -cxy * vx - (m + cyy) * vy
