r"""The ``history`` variables of a triaxial run (CONTRACT.md), which
:class:`~labquake.solver.drivers.triaxial.TriaxialRunner` streams to its run file.

The apparent friction of the history is the one of the press (Eqs. 1-3 of the seed
paper) on a plane at θ = 60° from the horizontal, the sawcut angle of the lab-earthquake
samples (docs/physics.md), so that calibration runs can be compared with them:

.. math::

    \sigma_n = \frac{\sigma_1 + \sigma_3}{2} + \frac{\sigma_1 - \sigma_3}{2} \cos 2\theta,
    \qquad \tau = \frac{\sigma_1 - \sigma_3}{2} \sin 2\theta, \qquad \mu = \tau / \sigma_n.
"""

from __future__ import annotations

from ..experiments._common import FAULT_ANGLE_DEG, friction_apparent

__all__ = ["DERIVED_VARIABLES", "FAULT_ANGLE_DEG", "HISTORY_VARIABLES", "SHEAR_MODULUS_MARBLE",
           "friction_apparent"]  # fmt: skip

SHEAR_MODULUS_MARBLE = 27.1e9  # Pa (docs/physics.md, bulk marble)

HISTORY_VARIABLES = {
    "sigma1": ("Pa", "axial stress from the plate forces (compression > 0)"),
    "sigma3": ("Pa", "confining stress"),
    "axial_strain": ("1", "axial strain from the start of axial loading (shortening > 0)"),
    "volumetric_strain": ("1", "area strain from the start of axial loading (dilatancy > 0)"),
    "differential_stress": ("Pa", "sigma1 - sigma3"),
    "kinetic_energy": ("J/m", "kinetic energy per width"),
    "strain_energy": ("J/m", "elastic energy stored in the contacts and membranes per width"),
    "membrane_strain_energy": ("J/m", "elastic energy stored in the membrane strips per width"),
    "damping_work": ("J/m", "work of the contact and global damping forces per width"),
    "damage_work": (
        "J/m",
        "work dissipated in the cohesive contacts per width: bond softening and fracture, plus "
        "sliding of broken contacts at P_res and energy released when contacts are lost",
    ),
    "friction_work": ("J/m", "work dissipated by plate and membrane friction per width"),
    "membrane_friction_work": ("J/m", "work dissipated by membrane-grain friction per width"),
    "pressure_work": ("J/m", "work of the confining pressure per width"),
    "external_work": ("J/m", "work of the plates and of the confining pressure per width"),
    "energy_residual": ("J/m", "energy balance residual (should be ~0)"),
    "stage": ("1", "loading stage (0 isotropic, 1 axial)"),
    "broken_fraction": ("1", "fraction of the initial bonds that are broken"),
}
# computed from the variables above when the dataset is built
DERIVED_VARIABLES = {
    "friction_apparent": (
        "1",
        "apparent friction tau / sigma_n from sigma1 and sigma3 on a plane at fault_angle_deg "
        "(Eqs. 1-3)",
    ),
    "friction_fault": (
        "1",
        "fault friction (Eq. 6): NaN, the triaxial test has no fault",
    ),
}
