r"""Absorbing layers: damping that rises smoothly with depth, so that waves do not ring.

Physics reference: Section III of the seed paper ("attenuating the propagation and
reflexion of elastic waves through absorbing boundaries [Rajagopal et al. 2012]").  After
Rajagopal, Drozdz, Skelton, Lowe & Craster (2012, NDT & E International 51, 30-40), an
*absorbing layer with increasing damping*: inside a layer of thickness L at the outer
boundary of a continuum, every point gets a mass-proportional damping

.. math::

    f = -\alpha(X)\, m\, (v - v_{ref}), \qquad
    \alpha(X) = \alpha_{max} X^p, \quad X = \frac{L - d}{L} \in [0, 1],

with d the distance from the outer boundary and :math:`v_{ref}` the velocity of the
boundary's imposed motion (a plate: the layer damps waves, not the loading).  For a wave
well above α the amplitude decays as :math:`\exp(-\int \alpha\, dx / 2c)` each way, i.e.
by :math:`\exp(-\alpha_{max} L / ((p + 1) c))` over the round trip, so

.. math:: \alpha_{max} = \frac{(p + 1)\, c}{L} \ln\frac{1}{R_0}

sets that round-trip attenuation of the layer alone to :math:`R_0`.  Behind the layer, the
outer boundary carries viscous dashpots (:func:`add_boundary_dashpots`, Lysmer &
Kuhlemeyer 1969), which absorb a plane wave at normal incidence whatever its frequency,
in particular the long waves for which any layer is thin.  Measured
(:func:`reflection_experiment`, tables in ``docs/continuum.md``): a strong layer alone
(R0 = 0.01, p = 3) reflects 13 % of a normally incident pulse at one dominant wavelength
λ of thickness and 5 % at 2 λ, because a damping that reaches the wave's frequency within
a wavelength is itself an impedance contrast; dashpots alone reflect 1.7 % at normal
incidence but 6 % of a 2-D pulse hitting the boundary at all angles.  The default here is
the combination with a weak layer (R0 = 0.9, p = 2): at L = λ, 1.8 % (P) and 2.5 % (S) at
normal incidence and 1.5 % for the 2-D pulse; at L = λ/2, 2.5 %, 4.5 % and 2.6 %.  The
work of these forces is the energy radiated out of the model (``absorbed_work`` of the
energy balance).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "absorbing_damping",
    "add_absorbing_layer",
    "add_boundary_dashpots",
    "reflection_experiment",
    "segments_on_line",
]


def absorbing_damping(depth, thickness: float, alpha_max: float, power: float = 2.0):
    """Damping rate α [1/s] at ``depth`` [m] from the outer boundary (0 beyond the layer).

    Parameters
    ----------
    depth : array_like
        Distance from the outer boundary, into the body [m].
    thickness : float
        Layer thickness L [m].
    alpha_max : float
        Rate at the outer boundary [1/s].
    power : float
        Exponent p of the rise.
    """
    d = np.asarray(depth, float)
    x = np.clip((thickness - d) / thickness, 0.0, 1.0)
    return alpha_max * x**power


def add_absorbing_layer(
    model,
    points,
    *,
    origin,
    inward_normal,
    thickness: float,
    wave_speed: float,
    reflection: float = 0.9,
    power: float = 2.0,
    alpha_max: float | None = None,
    reference_velocity=(0.0, 0.0),
    reference_point: int | None = None,
) -> np.ndarray:
    """Give the points of a continuum within ``thickness`` of a straight outer boundary an
    absorbing damping (in place, on ``model.point_alpha`` and ``model.point_vref``).

    Parameters
    ----------
    model : Model
    points : array_like of int
        Candidate points (e.g. ``ContinuumPart.points``).
    origin, inward_normal : array_like of shape (2,)
        A point of the outer boundary line and its normal pointing into the body.
    thickness : float
        Layer thickness L [m].
    wave_speed : float
        Wave speed c the layer is tuned for [m/s] (the P-wave speed: S waves, slower,
        are attenuated more).
    reflection : float
        Target round-trip attenuation R0 that sets ``alpha_max`` (see the module notes).
    power : float
        Exponent p of the rise.
    alpha_max : float, optional
        Rate at the outer boundary [1/s]; overrides ``reflection``.
    reference_velocity : array_like of shape (2,)
        Velocity of the imposed boundary motion [m/s].
    reference_point : int, optional
        A point whose velocity is the reference instead (a point of the plate the layer
        sits on, so that it follows the plate in any stage).

    Returns
    -------
    ndarray
        The points that received a damping.
    """
    for name, value in (("thickness", thickness), ("wave_speed", wave_speed), ("power", power)):
        if not (np.isfinite(value) and value > 0):
            raise ValueError(f"absorbing layer {name} is {value!r}; expected a positive number")
    if not 0.0 < reflection < 1.0:
        raise ValueError(f"absorbing layer reflection is {reflection!r}; expected 0 < R0 < 1")
    n = np.asarray(inward_normal, float)
    n = n / np.linalg.norm(n)
    if alpha_max is None:
        alpha_max = (power + 1.0) * wave_speed / thickness * np.log(1.0 / reflection)
    points = np.asarray(points, np.int64)
    depth = (model.point_q[points] - np.asarray(origin, float)) @ n
    alpha = absorbing_damping(depth, thickness, alpha_max, power)
    inside = alpha > 0
    # overlapping layers (a corner) keep the larger damping
    model.point_alpha[points[inside]] = np.maximum(model.point_alpha[points[inside]], alpha[inside])
    model.point_vref[points[inside]] = np.asarray(reference_velocity, float)
    if reference_point is not None:
        model.point_vref_src[points[inside]] = int(reference_point)
    return points[inside]


def segments_on_line(model, segments, origin, normal, tol: float) -> np.ndarray:
    """The segments (of ``segments``) whose two ends lie within ``tol`` [m] of the line
    through ``origin`` with normal ``normal``."""
    segments = np.asarray(segments, np.int64)
    pos = model.vertex_positions()
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    da = np.abs((pos[model.seg_a[segments]] - origin) @ n)
    db = np.abs((pos[model.seg_b[segments]] - origin) @ n)
    return segments[(da <= tol) & (db <= tol)]


def add_boundary_dashpots(model, segments, material, reference_velocity=(0.0, 0.0)) -> None:
    r"""Viscous dashpots on boundary segments of a continuum (in place, on
    ``model.point_dashpot`` and ``model.point_vref``).

    Each segment of length ℓ, unit normal n and tangent t gives each of its two end points
    the half :math:`\tfrac{\ell}{2}(\rho c_P\, n n^T + \rho c_S\, t t^T)` (Lysmer &
    Kuhlemeyer 1969): the impedance of a plane wave leaving at normal incidence, which it
    absorbs whatever its frequency.  Behind an absorbing layer they take the long waves
    the layer is too thin for.
    """
    segments = np.asarray(segments, np.int64)
    pos = model.vertex_positions()
    a, b = model.seg_a[segments], model.seg_b[segments]
    e = pos[b] - pos[a]
    length = np.linalg.norm(e, axis=1)
    t = e / length[:, None]
    zp = material.density * material.p_wave_speed
    zs = material.density * material.s_wave_speed
    # n n^T + t t^T = I, so C = zs I + (zp - zs) n n^T with n = (t_y, -t_x)
    cxx = 0.5 * length * (zs + (zp - zs) * t[:, 1] ** 2)
    cxy = 0.5 * length * (-(zp - zs) * t[:, 0] * t[:, 1])
    cyy = 0.5 * length * (zs + (zp - zs) * t[:, 0] ** 2)
    for ends in (a, b):
        p = model.vert_point[ends]
        if np.any(p < 0):
            raise ValueError("dashpots need deformable boundary points (continuum segments)")
        np.add.at(model.point_dashpot[:, 0], p, cxx)
        np.add.at(model.point_dashpot[:, 1], p, cxy)
        np.add.at(model.point_dashpot[:, 2], p, cyy)
        model.point_vref[p] = np.asarray(reference_velocity, float)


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

    Returns
    -------
    dict
        ``R`` (amplitude), ``thickness`` [m], ``wavelength`` [m], ``alpha_max`` [1/s],
        ``steps``.
    """
    from ..contact.czm import CZMParams
    from ..continuum.fem import ElasticMaterial, add_continuum
    from ..continuum.mesh import graded_mesh
    from ..dynamics import Simulation
    from ..model import empty_model

    if wave not in ("P", "S"):
        raise ValueError(f"wave is {wave!r}; expected 'P' or 'S'")
    if end not in ("free", "fixed"):
        raise ValueError(f"end is {end!r}; expected 'free' or 'fixed'")
    mat = material or ElasticMaterial(70e9, 0.29, 2700.0)
    c_tuned = mat.p_wave_speed
    c = mat.p_wave_speed if wave == "P" else mat.s_wave_speed
    w = 0.2e-3
    h = w / elements_per_width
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
