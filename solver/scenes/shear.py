"""The periodic direct-shear scene (``labquake.solver.experiments.shear``): the minimal scene for
long event catalogues.

Keys (SI units): ``length`` [m] of the fault, which is also the period along it;
``layer_thickness`` [m] of each grain layer; ``grain_size`` [m]; ``sample_thickness`` [m] of
marble between each layer and its loading block; ``block_height`` [m] of each loading block;
the contact law ``k`` [Pa/m], ``p_lim``, ``p_res`` [Pa], ``delta_res``, ``delta_loss`` [m],
``gamma`` [1]; ``czm_weighting`` (``"per_side"``, the default: each side of a grain
interface applies the law, as in the paper's calibration; ``"shared"``: they share it, the
interface is the law); ``density`` [kg/m^3], ``youngs_modulus`` [Pa], ``poisson_ratio`` [1]
of the marble; ``normal_stress`` [Pa] (constant, servo-controlled: ``servo_time`` [s],
``servo_speed`` [m/s]); ``plate_velocity`` [m/s] of the upper plate; ``shear_stiffness``
[Pa/m] of the loading system per fault area (the blocks' G_b / (2 H_b));
``absorbing_thickness`` [m] (default: half the block height); ``time_step`` [s] (the run
uses the stable bound instead when that is smaller, and says so); ``t_end`` [s]; ``seed``.
Numerics: ``mesh_growth``, ``mesh_h_max`` [m] (default L / 10), ``lloyd_iterations``,
``fault_surface`` (``"grains"`` or ``"flat"``), ``time_step_bound`` (``"eigen"`` or
``"gershgorin"``), ``contact_margin`` [m], ``damping`` (``"explicit"`` or the experimental
``"split"``, see the sawcut scenes), ``device`` (``"cpu"`` or ``"cuda"``, as for the
sawcut scenes). Stage 1: ``isotropic_duration`` [s] (at most; the
normal loading), ``isotropic_tolerance`` [1], ``isotropic_damping`` [1/s]. Output:
``station_spacing`` [m], ``output_interval``, ``history_interval``, ``snapshot_interval``
[s], as for the sawcut scenes.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..contact.czm import CZMParams
from ._base import (
    check_loading_after_isotropic,
    check_poisson,
    check_ranges,
    coerce_fields,
    spec_of,
)

__all__ = ["ShearScene"]


@dataclass(frozen=True)
class ShearScene:
    """A periodic direct-shear fault (defaults: the bundled ``shear`` scene)."""

    name: str = "shear"
    kind: str = "shear"
    length: float = 2e-3
    layer_thickness: float = 200e-6
    grain_size: float = 50e-6
    sample_thickness: float = 500e-6
    block_height: float = 1e-3
    k: float = 7.84e14
    p_lim: float = 50e6
    p_res: float = 10e6
    delta_res: float = 1e-6
    delta_loss: float = 2e-6
    gamma: float = 0.3
    czm_weighting: str = "per_side"  # or "shared" (docs/physics.md, "Weighting")
    density: float = 2700.0
    youngs_modulus: float = 70e9
    poisson_ratio: float = 0.29
    normal_stress: float = 50e6
    plate_velocity: float = 0.3
    shear_stiffness: float = 5e12
    time_step: float = 1.5e-9
    t_end: float = 250e-6
    seed: int = 0
    absorbing_thickness: float | None = None
    mesh_growth: float = 1.2
    mesh_h_max: float | None = None
    lloyd_iterations: int = 10
    fault_surface: str = "grains"
    time_step_bound: str = "eigen"
    contact_margin: float | None = None
    damping: str = "explicit"
    device: str = "cpu"
    servo_time: float = 2e-6
    servo_speed: float = 1.0
    isotropic_duration: float = 30e-6
    isotropic_tolerance: float = 0.02
    isotropic_damping: float | None = None
    station_spacing: float | None = None
    output_interval: float | None = None
    history_interval: float | None = None
    snapshot_interval: float | None = None

    def __post_init__(self):
        coerce_fields(self)
        if self.kind != "shear":
            raise ValueError(f"scene key 'kind' is {self.kind!r}; expected 'shear'")
        check_ranges(
            self,
            positive=("length", "layer_thickness", "grain_size", "sample_thickness",
                      "block_height", "density", "youngs_modulus", "normal_stress",
                      "plate_velocity", "shear_stiffness", "time_step", "t_end",
                      "mesh_growth", "isotropic_duration", "servo_time", "servo_speed"),
            nonnegative=("lloyd_iterations", "seed"),
            unit_interval=("gamma", "isotropic_tolerance"),
            optional_positive=("absorbing_thickness", "mesh_h_max", "contact_margin",
                               "isotropic_damping", "station_spacing", "output_interval",
                               "history_interval", "snapshot_interval"),
        )  # fmt: skip
        if self.mesh_growth < 1.0:
            raise ValueError(f"scene key 'mesh_growth' is {self.mesh_growth!r}; expected >= 1")
        check_poisson(self, "poisson_ratio")
        check_loading_after_isotropic(self)
        if self.czm_weighting not in ("per_side", "shared"):
            raise ValueError(
                f"scene key 'czm_weighting' is {self.czm_weighting!r}; expected 'per_side' "
                "(each side of a grain interface applies the law) or 'shared' (they share it)"
            )
        _ = self.czm
        _ = self.spec()

    @property
    def czm(self) -> CZMParams:
        return CZMParams(
            self.k, self.p_lim, self.p_res, self.delta_res, self.delta_loss, self.gamma
        )

    # what the fault runner reads off every fault scene
    @property
    def fault_angle_deg(self) -> float:
        return 0.0

    @property
    def sigma3(self) -> float:
        """The normal stress (the shear scene's confinement), for the runner's history."""
        return self.normal_stress

    def spec(self):
        """The ``ShearSpec`` of this scene (``labquake.solver.experiments.shear``)."""
        from ..experiments.shear import ShearSpec

        return spec_of(self, ShearSpec)
