"""The triaxial calibration scene (Section II of the seed paper, Table 1)."""

from __future__ import annotations

from dataclasses import dataclass

from ..contact.czm import CZMParams
from ._base import check_loading_after_isotropic, check_ranges, coerce_fields

__all__ = ["Scene"]


@dataclass(frozen=True)
class Scene:
    """The triaxial calibration test of Section II (Table 1 values at paper scale).

    Lengths [m], stresses [Pa], times [s], velocities [m/s], densities [kg/m^3].
    """

    name: str = "triaxial"
    kind: str = "triaxial"
    # sample and grains
    width: float = 15.88e-3
    height: float = 38.10e-3
    grain_size: float = 180e-6
    density: float = 2700.0
    seed: int = 0
    lloyd_iterations: int = 10
    # contact law (Table 1)
    k: float = 2.20e14
    p_lim: float = 50e6
    p_res: float = 10e6
    delta_res: float = 4e-6
    delta_loss: float = 8e-6
    gamma: float = 0.3
    czm_weighting: str = "per_side"  # or "shared" (docs/physics.md, "Weighting")
    plate_friction: float = 0.3
    # confinement: "pressure" (σ3 applied directly to the grain edges of the lateral skin;
    # the default: shown equivalent to the membranes in docs/solver.md) or "membrane" (the
    # paper's elastic membranes, Figure 1B; folded-back segments are unloaded, a remedy
    # that is not energy-conserving in general, and the strip has no self-contact)
    confinement: str = "pressure"
    membrane_modulus: float = 1e6
    membrane_thickness: float = 0.2e-3
    membrane_density: float = 2200.0  # rubber x2: mass scaling, see docs/solver.md
    membrane_friction: float = 0.3
    membrane_penalty: float = 0.5  # membrane-grain contact stiffness / k
    membrane_resolution: float = 3.0  # membrane segments per grain size
    # loading
    sigma3: float = 40e6
    plate_velocity: float = 1.0
    axial_strain_max: float = 0.015
    isotropic_duration: float = 60e-6
    isotropic_damping: float = 2e5
    isotropic_tolerance: float = 0.02
    axial_damping: float = 0.0
    # numerics and output
    time_step: float = 2e-9  # Table 1: 5 ns, above the damped bound (docs/solver.md)
    history_interval: float = 1e-6
    n_snapshots: int = 9
    t_end: float | None = None  # [s] an end of the run before axial_strain_max, if given

    def __post_init__(self):
        coerce_fields(self)
        check_ranges(
            self,
            positive=("width", "height", "grain_size", "density", "time_step",
                      "history_interval", "axial_strain_max", "plate_velocity",
                      "membrane_modulus", "membrane_thickness", "membrane_density",
                      "membrane_penalty", "membrane_resolution"),
            nonnegative=("sigma3", "isotropic_duration", "isotropic_damping", "axial_damping",
                         "membrane_friction", "plate_friction", "lloyd_iterations", "seed"),
            optional_positive=("t_end",),
            unit_interval=("gamma", "isotropic_tolerance"),
        )  # fmt: skip
        check_loading_after_isotropic(self)
        if self.n_snapshots < 1:
            raise ValueError(f"scene key 'n_snapshots' is {self.n_snapshots!r}; expected >= 1")
        if self.confinement not in ("membrane", "pressure"):
            raise ValueError(
                f"scene key 'confinement' is {self.confinement!r}; expected 'membrane' or "
                "'pressure'"
            )
        if self.czm_weighting not in ("per_side", "shared"):
            raise ValueError(
                f"scene key 'czm_weighting' is {self.czm_weighting!r}; expected 'per_side' "
                "(each side of a grain interface applies the law) or 'shared' (they share it)"
            )
        if self.kind != "triaxial":
            raise ValueError(f"scene key 'kind' is {self.kind!r}; expected 'triaxial'")
        _ = self.czm  # validates the law

    @property
    def czm(self) -> CZMParams:
        return CZMParams(
            self.k, self.p_lim, self.p_res, self.delta_res, self.delta_loss, self.gamma
        )
