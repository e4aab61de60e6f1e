r"""Run-file datasets of a triaxial run (CONTRACT.md groups ``history`` and ``grains``).

The apparent friction of the history is the one of the press (Eqs. 1-3 of the seed
paper) on a plane at θ = 60° from the horizontal, the sawcut angle of the lab-earthquake
samples (docs/physics.md), so that calibration runs can be compared with them:

.. math::

    \sigma_n = \frac{\sigma_1 + \sigma_3}{2} + \frac{\sigma_1 - \sigma_3}{2} \cos 2\theta,
    \qquad \tau = \frac{\sigma_1 - \sigma_3}{2} \sin 2\theta, \qquad \mu = \tau / \sigma_n.
"""

from __future__ import annotations

import numpy as np
import xarray as xr

from labquake import __version__

from ..experiments._common import FAULT_ANGLE_DEG, friction_apparent
from ..scenes import Scene, scene_to_toml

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


def history_dataset(records: dict[str, list]) -> xr.Dataset:
    """``history`` group from per-sample lists (keys: ``time`` and HISTORY_VARIABLES)."""
    time = np.asarray(records["time"], float)
    data = {}
    for name, (units, long_name) in HISTORY_VARIABLES.items():
        attrs = {"units": units, "long_name": long_name}
        data[name] = ("time", np.asarray(records[name], float), attrs)
    derived = {
        "friction_apparent": friction_apparent(records["sigma1"], records["sigma3"]),
        "friction_fault": np.full(time.size, np.nan),
    }
    for name, (units, long_name) in DERIVED_VARIABLES.items():
        data[name] = ("time", derived[name], {"units": units, "long_name": long_name})
    ds = xr.Dataset(data, coords={"time": ("time", time)})
    ds["time"].attrs.update(units="s", long_name="time since the start of the run")
    return ds


def grains_dataset(times, x, y, damage, area) -> xr.Dataset:
    """``grains`` group: snapshots of centroids and relative damage."""
    dims = ("snapshot", "grain")
    ds = xr.Dataset(
        {
            "x": (dims, np.asarray(x), {"units": "m", "long_name": "grain centroid x"}),
            "y": (dims, np.asarray(y), {"units": "m", "long_name": "grain centroid y"}),
            "damage": (
                dims,
                np.asarray(damage),
                {"units": "1", "long_name": "grain relative damage"},
            ),
            "area": ("grain", np.asarray(area), {"units": "m2", "long_name": "grain area"}),
        },
        coords={"snapshot_time": ("snapshot", np.asarray(times, float))},
    )
    ds["snapshot_time"].attrs.update(units="s", long_name="time of the snapshot")
    return ds


def root_dataset(scene: Scene, n_grains: int) -> xr.Dataset:
    """Root group of a run without a fault: the required attributes only."""
    return xr.Dataset(
        attrs={
            "schema_version": "1",
            "source": "labquake.solver",
            "shear_modulus": SHEAR_MODULUS_MARBLE,
            "out_of_plane_width": 1.0,
            "density": scene.density,
            "scene": scene.name,
            "config": scene_to_toml(scene),
            "seed": int(scene.seed),
            "sigma3": scene.sigma3,
            "fault_angle_deg": FAULT_ANGLE_DEG,  # of the history's friction_apparent
            "czm_weighting": scene.czm_weighting,
            "n_grains": int(n_grains),
            "labquake_version": __version__,
        }
    )


def write_triaxial_run(path, scene, n_grains, history, grains, status="complete") -> None:
    """Write the run file (atomically: ``.partial`` then rename).

    ``status`` is recorded as a root attribute: ``"complete"``, ``"running"`` for a
    checkpoint written during the run, or ``"failed: <reason>"``; ``grains`` may be None
    (no snapshot yet).
    """
    from labquake.data_schema.run import _write_run

    root = root_dataset(scene, n_grains)
    root.attrs["status"] = status
    groups = {"history": history}
    if grains is not None:
        groups["grains"] = grains
    # (simulate holds the run file's lock; each checkpoint replaces the last)
    _write_run(root, path, groups=groups, overwrite=True)
