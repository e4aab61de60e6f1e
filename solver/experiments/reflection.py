"""The reflection experiment: how much of an elastic pulse an absorbing layer sends back.

A measurement of the loading system's absorbing layers
(:mod:`labquake.solver.loading.absorbing`) on a strip of continuum, stepped by the same
:class:`~labquake.solver.integration.dynamics.Simulation` as every scene.
"""

from __future__ import annotations

import numpy as np

from ..contact.czm import CZMParams
from ..continuum.fem import ElasticMaterial, add_continuum
from ..continuum.mesh import graded_mesh
from ..integration.dynamics import Simulation
from ..loading.absorbing import add_absorbing_layer, add_boundary_dashpots, segments_on_line
from ..model import empty_model

__all__ = ["reflection_experiment"]


def reflection_experiment(
    thickness_wavelengths: float,
    *,
    wave: str = "P",
    reflection: float = 0.9,
    power: float = 2.0,
    alpha_max: float | None = None,
    elements_per_width: int = 8,
    dashpots: bool = True,
    end: str = "free",
    material=None,
    frequency: float | None = None,
    element_size: float | None = None,
) -> dict:
    """Amplitude reflection coefficient of an absorbing layer, measured.

    A plane pulse (Gaussian displacement of half-width w, one-way: v = -c u') travels
    along a strip with rollers on its long sides (P: the sides slide, S: they do not
    move along the strip) into an absorbing layer ending in a free boundary; the layer is
    tuned for the P-wave speed.  The end is free (``end="free"``), with boundary dashpots
    when ``dashpots`` (thickness 0: dashpots alone; no layer and no dashpots: R = 1), or
    fixed (``end="fixed"``: a rigid plate, where dashpots do nothing).  After everything
    it sends back has left it, the energy in front of the layer, over the incident
    energy, is R².  Thickness is given in
    dominant wavelengths of the pulse's strain energy, λ = 2π w / √2 (the peak of
    k² exp(-k² w² / 2)).

    By default the pulse has w = 0.2 mm and eight elements per w.  A scene's own
    configuration is measured with ``frequency`` [Hz] (the pulse's dominant frequency
    c / λ, c the wave's speed in ``material``) and ``element_size`` [m] (the mesh size of
    the scene's layer), e.g. a sawcut block's layer at the frequency its sample rings at.

    Returns
    -------
    dict
        ``R`` (amplitude), ``thickness`` [m], ``wavelength`` [m], ``frequency`` [Hz],
        ``alpha_max`` [1/s], ``steps``.
    """
    if wave not in ("P", "S"):
        raise ValueError(f"wave is {wave!r}; expected 'P' or 'S'")
    if end not in ("free", "fixed"):
        raise ValueError(f"end is {end!r}; expected 'free' or 'fixed'")
    mat = material or ElasticMaterial(70e9, 0.29, 2700.0)
    c_tuned = mat.p_wave_speed
    c = mat.p_wave_speed if wave == "P" else mat.s_wave_speed
    w = 0.2e-3 if frequency is None else np.sqrt(2.0) * c / (2 * np.pi * frequency)
    h = w / elements_per_width if element_size is None else float(element_size)
    lam = 2 * np.pi * w / np.sqrt(2.0)
    layer = thickness_wavelengths * lam
    x0 = 4 * w
    x_l = x0 + 2 * layer + 12 * w
    length = x_l + layer
    height = 4 * h
    mesh = graded_mesh([[0, 0], [length, 0], [length, height], [0, height]], h, frontier=None,
                       seed=0)  # fmt: skip
    model, part = add_continuum(empty_model(h), mesh, mat)
    comp = 0 if wave == "P" else 1
    xi = mesh.nodes[:, 0] - x0
    g = np.exp(-((xi / w) ** 2))
    model.point_q[:, comp] += 1e-6 * g
    model.point_v[:, comp] = -c * 1e-6 * (-2 * xi / w**2) * g
    absorbing = np.zeros(0, np.int64)
    if layer > 0:
        absorbing = add_absorbing_layer(
            model, part.points, origin=(length, 0.0), inward_normal=(-1.0, 0.0),
            thickness=layer, wave_speed=c_tuned, reflection=reflection, power=power,
            alpha_max=alpha_max,
        )  # fmt: skip
    end_segments = segments_on_line(model, part.segments, (length, 0.0), (1.0, 0.0), 1e-3 * h)
    if dashpots and end == "free":
        add_boundary_dashpots(model, end_segments, mat)
    sim = Simulation(model, CZMParams(1e14, 50e6, 10e6, 2e-6, 4e-6), 1e-12)
    sim.dt = 0.5 * sim.critical_time_step()
    y = mesh.nodes[:, 1]
    sides = part.points[(np.abs(y) < 1e-15) | (np.abs(y - height) < 1e-15)]
    sim.hold_points(sides, directions=(1 - comp,), velocity=0.0)
    if end == "fixed":
        ends = np.unique(model.vert_point[np.concatenate([model.seg_a[end_segments],
                                                          model.seg_b[end_segments]])])  # fmt: skip
        sim.hold_points(ends, velocity=0.0)
    incident = sim.kinetic_energy() + sim.elastic_energy()
    steps = round(((x_l - x0) + 2 * layer + 6 * w) / c / sim.dt)
    sim.run(steps)
    front = _energy_before(model, x_l)
    return {
        "R": float(np.sqrt(front / incident)),
        "thickness": float(layer),
        "wavelength": float(lam),
        "frequency": float(c / lam),
        "alpha_max": float(model.point_alpha[absorbing].max()) if absorbing.size else 0.0,
        "steps": int(steps),
    }


def _energy_before(model, x_end):
    """Kinetic energy of the points and strain energy of the triangles in x < x_end [J/m]."""
    q, v = model.point_q, model.point_v
    front = q[:, 0] < x_end
    kinetic = 0.5 * np.sum((v[front] ** 2).sum(axis=1) / model.point_invm[front])
    f = np.einsum("eki,ekj->eij", q[model.tri], model.tri_dndx)
    eps = 0.5 * (f + f.transpose(0, 2, 1)) - np.eye(2)
    tr = eps[:, 0, 0] + eps[:, 1, 1]
    dens = 0.5 * model.tri_lam * tr**2 + model.tri_mu * np.einsum("eij,eij->e", eps, eps)
    centroid = q[model.tri].mean(axis=1)[:, 0]
    return float(kinetic + np.sum((model.tri_area * dens)[centroid < x_end]))
