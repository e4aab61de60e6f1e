"""Slow, obvious reference of the finite-element forces (for tests only).

Textbook matrices, element by element: the strain-displacement matrix B (3 x 6) and the
plane-strain elasticity matrix D (3 x 3) in Voigt notation (engineering shear strain), the
rotation of a co-rotational element from ``scipy.linalg.polar`` (an SVD, independent of the
kernel's closed form).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import polar


def _b_matrix(dndx):
    b = np.zeros((3, 6))
    for i in range(3):
        b[0, 2 * i] = dndx[i, 0]
        b[1, 2 * i + 1] = dndx[i, 1]
        b[2, 2 * i] = dndx[i, 1]
        b[2, 2 * i + 1] = dndx[i, 0]
    return b


def _d_matrix(lam, mu):
    return np.array([[lam + 2 * mu, lam, 0.0], [lam, lam + 2 * mu, 0.0], [0.0, 0.0, mu]])


def fem_forces_reference(model, point_q=None, point_v=None):
    """Elastic forces, Rayleigh damping forces (both (n_points, 2) [N/m]) and strain energy
    [J/m] of the model's triangles."""
    q = model.point_q if point_q is None else point_q
    v = model.point_v if point_v is None else point_v
    f_el = np.zeros_like(q)
    f_d = np.zeros_like(q)
    energy = 0.0
    for e, corners in enumerate(model.tri):
        dndx = model.tri_dndx[e]
        x = q[corners]
        # reference corner positions are recovered from F = I at rest: X_i with
        # sum_i X_i (x) grad N_i = I; here the displacement is taken in the element frame
        f = x.T @ dndx  # deformation gradient
        r = polar(f)[0] if model.corotational else np.eye(2)
        b = _b_matrix(dndx)
        d = _d_matrix(model.tri_lam[e], model.tri_mu[e])
        local = x @ r  # rows: R^T x_i
        grad = local.T @ dndx  # R^T F
        eps = np.array([grad[0, 0] - 1.0, grad[1, 1] - 1.0, grad[0, 1] + grad[1, 0]])
        sigma = d @ eps
        a = model.tri_area[e]
        energy += 0.5 * a * eps @ sigma
        f_local = -a * b.T @ sigma
        f_el[corners] += f_local.reshape(3, 2) @ r.T
        if model.tri_beta[e] > 0:
            gv = (v[corners] @ r).T @ dndx
            rate = np.array([gv[0, 0], gv[1, 1], gv[0, 1] + gv[1, 0]])
            fd_local = -a * b.T @ (model.tri_beta[e] * d @ rate)
            f_d[corners] += fd_local.reshape(3, 2) @ r.T
    return f_el, f_d, energy
