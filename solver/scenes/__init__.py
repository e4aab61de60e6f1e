"""Scenes: frozen dataclass defaults overridden by TOML files and keyword overrides.

A scene file is flat TOML whose keys are :class:`Scene` fields.  Bundled scenes live in
``solver/scenes/*.toml`` and are loaded by name.  Unknown keys are an error that names the
key and the nearest valid one.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import asdict, dataclass, fields, replace
from importlib import resources
from pathlib import Path

from ..contact.czm import CZMParams

__all__ = ["Scene", "bundled_scenes", "load_scene", "scene_to_toml"]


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

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if f.type in ("float", float):
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ValueError(
                        f"scene key {f.name!r} is {value!r}; expected a number"
                    ) from None
                if not math.isfinite(value):
                    raise ValueError(f"scene key {f.name!r} is {value!r}; expected a finite number")
                object.__setattr__(self, f.name, value)
            elif f.type in ("int", int):
                if isinstance(value, bool) or not float(value).is_integer():
                    raise ValueError(f"scene key {f.name!r} is {value!r}; expected an integer")
                object.__setattr__(self, f.name, int(value))
        positive = ("width", "height", "grain_size", "density", "time_step", "history_interval",
                    "axial_strain_max", "plate_velocity", "membrane_modulus",
                    "membrane_thickness", "membrane_density", "membrane_penalty",
                    "membrane_resolution")  # fmt: skip
        for name in positive:
            if getattr(self, name) <= 0:
                raise ValueError(f"scene key {name!r} is {getattr(self, name)!r}; expected > 0")
        for name in ("sigma3", "isotropic_duration", "isotropic_damping", "axial_damping",
                     "membrane_friction", "plate_friction"):  # fmt: skip
            if getattr(self, name) < 0:
                raise ValueError(f"scene key {name!r} is {getattr(self, name)!r}; expected >= 0")
        if self.confinement not in ("membrane", "pressure"):
            raise ValueError(
                f"scene key 'confinement' is {self.confinement!r}; expected 'membrane' or "
                "'pressure'"
            )
        if self.kind != "triaxial":
            raise ValueError(f"scene key 'kind' is {self.kind!r}; expected 'triaxial'")
        _ = self.czm  # validates the law

    @property
    def czm(self) -> CZMParams:
        return CZMParams(
            self.k, self.p_lim, self.p_res, self.delta_res, self.delta_loss, self.gamma
        )


def bundled_scenes() -> list[str]:
    """Names of the scenes shipped with labquake."""
    folder = resources.files("labquake.solver.scenes")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _check_keys(keys, where):
    valid = [f.name for f in fields(Scene)]
    for key in keys:
        if key not in valid:
            near = difflib.get_close_matches(key, valid, n=1, cutoff=0.0)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ValueError(f"unknown scene key {key!r} in {where}{hint}")


def load_scene(name_or_path, **overrides) -> Scene:
    """A bundled scene by name, or a scene TOML file, with keyword overrides.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        ``"triaxial"``, ``"triaxial-small"`` (see :func:`bundled_scenes`) or a TOML path.
    **overrides
        Scene keys, e.g. ``sigma3=120e6``.

    Raises
    ------
    ValueError
        Unknown scene name or key (the message names the nearest valid key), bad value.
    """
    text = None
    name = str(name_or_path)
    if name in bundled_scenes():
        text = (resources.files("labquake.solver.scenes") / f"{name}.toml").read_text()
        where = f"bundled scene {name!r}"
    else:
        path = Path(name_or_path)
        if not path.is_file():
            near = difflib.get_close_matches(name, bundled_scenes(), n=1, cutoff=0.0)
            raise ValueError(
                f"scene {name!r} is neither a bundled scene {bundled_scenes()} nor a file"
                + (f"; did you mean {near[0]!r}?" if near else "")
            )
        text = path.read_text()
        where = f"scene file {str(path)!r}"
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where} is not valid TOML: {exc}") from None
    _check_keys(data, where)
    _check_keys(overrides, "overrides")
    data.update(overrides)
    return Scene(**data)


def scene_to_toml(scene: Scene) -> str:
    """The resolved scene as flat TOML (what the run file stores in ``config``)."""
    lines = []
    for key, value in asdict(scene).items():
        if isinstance(value, str):
            lines.append(f'{key} = "{value}"')
        elif isinstance(value, float):
            lines.append(f"{key} = {value!r}")
        else:
            lines.append(f"{key} = {value}")
    return "\n".join(lines) + "\n"


def with_overrides(scene: Scene, **overrides) -> Scene:
    """A copy of ``scene`` with some keys changed (keys checked like :func:`load_scene`)."""
    _check_keys(overrides, "overrides")
    return replace(scene, **overrides)
