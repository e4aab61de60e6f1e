"""Scenes: frozen dataclass defaults per kind, overridden by TOML files and keywords.

A scene file is flat TOML; its ``kind`` (``"triaxial"`` when absent, or ``"sawcut"``)
picks the dataclass whose fields are its keys.  Bundled scenes live in
``solver/scenes/*.toml`` and are loaded by name.  Unknown keys are an error that names the
key and the nearest valid one; every value is type-checked.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from dataclasses import fields, replace
from importlib import resources
from pathlib import Path

from ._base import check_keys, scene_to_toml
from .sawcut import SawcutScene
from .shear import ShearScene
from .triaxial import Scene

__all__ = [
    "SCENE_KINDS",
    "SawcutScene",
    "Scene",
    "ShearScene",
    "bundled_scenes",
    "load_scene",
    "scene_from_toml",
    "scene_to_toml",
]

SCENE_KINDS = {"triaxial": Scene, "sawcut": SawcutScene, "shear": ShearScene}
# keys that scale with the grain size d (docs/physics.md: k ~ 1/d, gaps ~ d), unless given
_SCALED_WITH_GRAIN = {"k": -1, "delta_res": 1, "delta_loss": 1, "contact_margin": 1}


def bundled_scenes() -> list[str]:
    """Names of the scenes shipped with labquake."""
    folder = resources.files("labquake.solver.scenes")
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def _kind_class(kind, where):
    if kind not in SCENE_KINDS:
        near = difflib.get_close_matches(str(kind), list(SCENE_KINDS), n=1, cutoff=0.0)
        raise ValueError(
            f"scene key 'kind' is {kind!r} in {where}; expected one of {sorted(SCENE_KINDS)}"
            + (f"; did you mean {near[0]!r}?" if near else "")
        )
    return SCENE_KINDS[kind]


def load_scene(name_or_path, **overrides):
    """A bundled scene by name, or a scene TOML file, with keyword overrides.

    Parameters
    ----------
    name_or_path : str or os.PathLike
        A bundled scene (:func:`~labquake.solver.scenes.bundled_scenes`: ``"triaxial"``,
        ``"triaxial-small"``, ``"sawcut-S45"`` ... ``"sawcut-M180"``, ``"demo"``) or a TOML
        path.
    **overrides
        Scene keys, e.g. ``sigma3=120e6``.  For a sawcut or shear scene, overriding ``grain_size``
        rescales ``k`` (∝ 1/d), ``delta_res``, ``delta_loss`` and a set ``contact_margin``
        (∝ d) from the scene's values, as the paper does, unless they are overridden too.

    Returns
    -------
    Scene, SawcutScene or ShearScene

    Raises
    ------
    ValueError
        Unknown scene name or key (the message names the nearest valid key), bad value.
    """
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
        where = f"scene file {str(path)!r}"
        try:
            text = path.read_text(encoding="utf-8")
        except UnicodeDecodeError as exc:
            raise ValueError(f"{where} is not UTF-8 text (byte {exc.object[exc.start]:#04x} "
                             f"at offset {exc.start}); expected a TOML file, which is UTF-8"
                             ) from None  # fmt: skip
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where} is not valid TOML: {exc}") from None
    kind = overrides.get("kind", data.get("kind", "triaxial"))
    cls = _kind_class(kind, where)
    if "kind" in data and kind != data["kind"]:
        raise ValueError(f"override kind={kind!r}: {where} is a {data['kind']!r} scene, "
                         "whose keys are another kind's; choose a scene of that kind "
                         f"instead (bundled: {bundled_scenes()})")  # fmt: skip
    if "kind" not in data and "kind" not in overrides:
        # (an unknown key is then most likely another kind's)
        where = f"{where} (read as a 'triaxial' scene: it has no 'kind' key)"
    check_keys(cls, data, where)
    check_keys(cls, overrides, "overrides")
    if cls in (SawcutScene, ShearScene) and _positive(overrides.get("grain_size")):
        d0 = data.get("grain_size", cls.grain_size)
        factor = float(overrides["grain_size"]) / d0 if _positive(d0) else 1.0
        for key, power in _SCALED_WITH_GRAIN.items():
            if key not in overrides:
                default = next(f.default for f in fields(cls) if f.name == key)
                value = data.get(key, default)
                if value is not None:  # (a margin left to its default scales by itself)
                    data[key] = float(value) * factor**power
    data.update(overrides)
    return cls(**data)


def _positive(value) -> bool:
    """A positive finite number (a grain size to rescale by; any other value is left to the
    scene's own check, which names it)."""
    return (isinstance(value, int | float) and not isinstance(value, bool)
            and math.isfinite(value) and value > 0)  # fmt: skip


def scene_from_toml(text: str, where: str = "scene text"):
    """A scene from TOML text (e.g. a run file's ``config``), checked like a file."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where} is not valid TOML: {exc}") from None
    cls = _kind_class(data.get("kind", "triaxial"), where)
    check_keys(cls, data, where)
    return cls(**data)


def with_overrides(scene, **overrides):
    """A copy of ``scene`` with some keys changed (keys checked like :func:`load_scene`)."""
    check_keys(type(scene), overrides, "overrides")
    return replace(scene, **overrides)
