"""The sawcut lab-earthquake scenes (Section III of the seed paper, Table 2).

Keys (SI units): ``width``, ``height`` [m] of the sample; ``fault_angle_deg`` [deg];
``layer_thickness`` [m] of each grain layer; ``grain_size`` [m]; the contact law ``k``
[Pa/m], ``p_lim``, ``p_res`` [Pa], ``delta_res``, ``delta_loss`` [m], ``gamma`` [1];
``czm_weighting`` (``"per_side"``, the default: each side of a grain interface applies the
law, as in the paper's calibration; ``"shared"``: they share it, the interface is the law);
``density`` [kg/m^3], ``youngs_modulus`` [Pa], ``poisson_ratio`` [1] of the marble;
``sigma3`` [Pa]; ``plate_velocity`` [m/s] of the upper plate; ``time_step`` [s] (the run
uses the stable bound instead when that is smaller, and says so); ``t_end`` [s]; ``seed``.
Loading system: ``block_height`` [m], ``block_width`` [m] (default: the sample's width),
``apparatus_stiffness`` [N/m per metre of width], ``block_friction`` [1] (sample–block
Coulomb friction), ``block_poisson_ratio`` [1] (default: the one that gives the blocks a
steel piston's lateral expansion under axial load), ``absorbing_thickness`` [m] (default:
half the block height). Numerics:
``mesh_growth`` [1] (element size ratio between layers away from the fault), ``mesh_h_max``
[m] (default W/10), ``corotational`` (finite-rotation elements), ``lloyd_iterations``;
``fault_surface`` (``"grains"``: the layers' fault sides are made of whole grain edges,
rough at the grain scale as in the paper's Figure 6E; ``"flat"``: cut straight);
``time_step_bound`` (``"eigen"``: the stable step from the largest eigenvalues of the
stiffness and damping, about twice the ``"gershgorin"`` row-sum bound; the run uses 0.8 of
it); ``contact_margin`` [m] (Verlet margin of the contact list, default max(0.1 d, 1.5
δ_loss); it must exceed δ_loss: smaller is fewer candidate contacts, more rebuilds);
``damping`` (``"explicit"``: the contact dashpots as forces inside the step, which then
bound it with the springs; ``"split"``, experimental: each dashpot integrated exactly after
the step, stable at any step, so that only the springs and the continuum bound it, about
twice the explicit bound on the demo, but its splitting changes the demo's catalogue beyond
the run-to-run spread; docs/solver.md, "Split damping"); ``device`` (``"cpu"``, or
``"cuda"``: the time loop and the contact rebuild on a CUDA device, with explicit
damping; docs/solver.md, "On a CUDA device"). Stage 1: ``isotropic_duration`` [s]
(at most), ``isotropic_tolerance`` [1], ``isotropic_damping`` [1/s] (default π c_P / (H + 2
H_b)). Output: ``station_spacing`` [m] (default: the grain size), ``output_interval`` [s] of
the fault stations (default: 100 steps), ``history_interval`` [s] (default: 10 output
intervals), ``snapshot_interval`` [s] of the grain snapshots (default: t_end / 20).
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

__all__ = ["SawcutScene"]


@dataclass(frozen=True)
class SawcutScene:
    """A sawcut sample in the triaxial press (defaults: Table 2's S45 at full scale)."""

    name: str = "sawcut-S45"
    kind: str = "sawcut"
    width: float = 4e-3
    height: float = 8e-3
    fault_angle_deg: float = 60.0
    layer_thickness: float = 200e-6
    grain_size: float = 10e-6
    k: float = 3.92e15
    p_lim: float = 50e6
    p_res: float = 10e6
    delta_res: float = 0.2e-6
    delta_loss: float = 0.4e-6
    gamma: float = 0.3
    czm_weighting: str = "per_side"  # or "shared" (docs/physics.md, "Weighting")
    density: float = 2700.0
    youngs_modulus: float = 70e9
    poisson_ratio: float = 0.29
    sigma3: float = 45e6
    plate_velocity: float = 0.04
    time_step: float = 0.2e-9
    t_end: float = 5e-3
    seed: int = 0
    block_height: float = 2e-3
    block_width: float | None = None
    apparatus_stiffness: float = 2e10
    block_friction: float = 0.3
    block_poisson_ratio: float | None = None
    absorbing_thickness: float | None = None
    mesh_growth: float = 1.2
    mesh_h_max: float | None = None
    corotational: bool = False
    lloyd_iterations: int = 10
    fault_surface: str = "grains"
    time_step_bound: str = "eigen"
    contact_margin: float | None = None
    damping: str = "explicit"
    device: str = "cpu"
    isotropic_duration: float = 100e-6
    isotropic_tolerance: float = 0.02
    isotropic_damping: float | None = None
    station_spacing: float | None = None
    output_interval: float | None = None
    history_interval: float | None = None
    snapshot_interval: float | None = None

    def __post_init__(self):
        coerce_fields(self)
        if self.kind != "sawcut":
            raise ValueError(f"scene key 'kind' is {self.kind!r}; expected 'sawcut'")
        check_ranges(
            self,
            positive=("width", "height", "layer_thickness", "grain_size", "density",
                      "youngs_modulus", "plate_velocity", "time_step", "t_end", "block_height",
                      "apparatus_stiffness", "mesh_growth", "isotropic_duration"),
            nonnegative=("sigma3", "block_friction", "lloyd_iterations", "seed"),
            unit_interval=("gamma", "isotropic_tolerance"),
            optional_positive=("block_width", "absorbing_thickness", "mesh_h_max",
                               "contact_margin", "isotropic_damping", "station_spacing",
                               "output_interval",
                               "history_interval", "snapshot_interval"),
        )  # fmt: skip
        if self.mesh_growth < 1.0:
            raise ValueError(f"scene key 'mesh_growth' is {self.mesh_growth!r}; expected >= 1")
        check_poisson(self, "poisson_ratio")
        # (the blocks' own bound: the build's block_material refuses a negative one)
        check_poisson(self, "block_poisson_ratio", at_least=0.0, optional=True)
        check_loading_after_isotropic(self)
        if self.czm_weighting not in ("per_side", "shared"):
            raise ValueError(
                f"scene key 'czm_weighting' is {self.czm_weighting!r}; expected 'per_side' "
                "(each side of a grain interface applies the law) or 'shared' (they share it)"
            )
        _ = self.czm  # validates the law
        _ = self.spec()  # validates the geometry

    @property
    def czm(self) -> CZMParams:
        return CZMParams(
            self.k, self.p_lim, self.p_res, self.delta_res, self.delta_loss, self.gamma
        )

    def spec(self):
        """The ``SawcutSpec`` of this scene (``labquake.solver.experiments.sawcut``)."""
        from ..experiments.sawcut import SawcutSpec

        return spec_of(self, SawcutSpec)
