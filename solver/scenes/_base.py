"""What every scene kind shares: typed keys, checked names, TOML in and out.

A scene file is flat TOML whose keys are the fields of its kind's frozen dataclass (``kind``
picks the dataclass, ``"triaxial"`` when absent).  Unknown keys are an error that names the
key and the nearest valid one; values are type-checked (a bool is not a number).
"""

from __future__ import annotations

import difflib
import math
import types
import typing
from dataclasses import asdict, fields

__all__ = [
    "check_keys",
    "check_loading_after_isotropic",
    "check_poisson",
    "check_ranges",
    "coerce_fields",
    "field_type",
    "scene_to_toml",
    "spec_of",
]


def _allowed(f):
    """The base type of a field (float, int, bool, str) and whether it may be None."""
    tp = f.type
    if isinstance(tp, str):
        optional = "None" in tp
        base = tp.replace("| None", "").replace("None |", "").strip()
        return {"float": float, "int": int, "bool": bool, "str": str}.get(base, object), optional
    args = typing.get_args(tp) if isinstance(tp, types.UnionType) else ()
    if args:
        base = next(a for a in args if a is not type(None))
        return base, type(None) in args
    return tp, False


def field_type(f) -> type:
    """The base type of a scene dataclass field: float, int, bool or str."""
    return _allowed(f)[0]


def coerce_fields(obj) -> None:
    """Check and convert every field of a frozen scene dataclass in place."""
    for f in fields(obj):
        value = getattr(obj, f.name)
        base, optional = _allowed(f)
        if value is None:
            if optional:
                continue
            raise ValueError(f"scene key {f.name!r} is None; expected a {base.__name__}")
        if base is float:
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise ValueError(f"scene key {f.name!r} is {value!r}; expected a number")
            value = float(value)
            if not math.isfinite(value):
                raise ValueError(f"scene key {f.name!r} is {value!r}; expected a finite number")
        elif base is int:
            if (isinstance(value, bool) or not isinstance(value, int | float)
                    or not float(value).is_integer()):  # fmt: skip
                raise ValueError(f"scene key {f.name!r} is {value!r}; expected an integer")
            value = int(value)
            if not -(2**63) <= value < 2**63:
                # (every integer key is a count, a size or a seed, kept as int64 in the
                # arrays and the run file's attributes)
                raise ValueError(f"scene key {f.name!r} is {value!r}; expected an integer "
                                 "within int64 (|value| < 2**63)")  # fmt: skip
        elif base is bool:
            if not isinstance(value, bool):
                raise ValueError(f"scene key {f.name!r} is {value!r}; expected true or false")
        elif base is str:
            if not isinstance(value, str):
                raise ValueError(f"scene key {f.name!r} is {value!r}; expected a string")
            _check_text(f.name, value)
        object.__setattr__(obj, f.name, value)


def _check_text(name: str, value: str) -> None:
    """A string key as the run file's attributes can hold it: UTF-8 text without NUL
    characters (HDF5's strings end at one)."""
    try:
        value.encode("utf-8")
    except UnicodeEncodeError as exc:
        raise ValueError(f"scene key {name!r} is {value!r}; expected UTF-8 text (character "
                         f"{exc.start} cannot be encoded)") from None  # fmt: skip
    if "\x00" in value:
        raise ValueError(f"scene key {name!r} is {value!r}; expected text without NUL "
                         f"characters (one at position {value.index(chr(0))})")  # fmt: skip


def check_ranges(obj, positive=(), nonnegative=(), optional_positive=(), unit_interval=()):
    """Refuse keys out of range, naming the key, its value and what was expected
    (``unit_interval``: ratios in [0, 1], e.g. a damping ratio or a tolerance)."""
    for name in unit_interval:
        value = getattr(obj, name)
        if not 0.0 <= value <= 1.0:
            raise ValueError(f"scene key {name!r} is {value!r}; expected 0 <= {name} <= 1")
    for names, ok, expected in ((positive, lambda v: v > 0, "> 0"),
                                (nonnegative, lambda v: v >= 0, ">= 0"),
                                (optional_positive, lambda v: v is None or v > 0,
                                 "> 0 (or leave it out)")):  # fmt: skip
        for name in names:
            value = getattr(obj, name)
            if not ok(value):
                raise ValueError(f"scene key {name!r} is {value!r}; expected {expected}")


def check_poisson(obj, name, at_least=None, optional=False) -> None:
    """A Poisson ratio of an isotropic elastic solid: -1 < ν < 0.5 (at 0.5 the solid is
    incompressible, its P-wave speed and so the stable step unbounded), or ``at_least`` <=
    ν < 0.5 where the part it describes needs more; None where ``optional`` (a default
    derived from other keys)."""
    value = getattr(obj, name)
    if value is None and optional:
        return
    if at_least is None:
        ok, bound = -1.0 < value < 0.5, f"-1 < {name} < 0.5"
    else:
        ok, bound = at_least <= value < 0.5, f"{at_least:g} <= {name} < 0.5"
    if not ok:
        raise ValueError(f"scene key {name!r} is {value!r}; expected {bound}"
                         + (" (or leave it out)" if optional else ""))  # fmt: skip


def check_loading_after_isotropic(obj) -> None:
    """The run's end after its isotropic stage (stage 1 lasts at most
    ``isotropic_duration``; the loading stage runs from its end to ``t_end``): a ``t_end``
    inside it would end the run before any loading, and is refused naming both keys."""
    t_end, iso = obj.t_end, obj.isotropic_duration
    if t_end is not None and not t_end > iso:
        raise ValueError(
            f"scene key 't_end' is {t_end!r} s, not after the isotropic stage "
            f"('isotropic_duration' is {iso!r} s): the run would end before any loading; "
            "expected t_end > isotropic_duration (raise t_end or lower isotropic_duration)"
        )


def check_keys(cls, keys, where) -> None:
    valid = [f.name for f in fields(cls)]
    for key in keys:
        if key not in valid:
            near = difflib.get_close_matches(key, valid, n=1, cutoff=0.0)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ValueError(f"unknown scene key {key!r} in {where}{hint}")


def toml_string(value: str) -> str:
    """``value`` as a TOML basic string: quotes and backslashes escaped, and every control
    character (TOML allows none, DEL included, literally) as ``\\uXXXX``; the rest as is
    (a TOML file is UTF-8)."""
    out = []
    for ch in value:
        code = ord(ch)
        if ch in '"\\':
            out.append("\\" + ch)
        elif code < 0x20 or code == 0x7F:
            out.append(f"\\u{code:04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'


def scene_to_toml(scene) -> str:
    """The resolved scene as flat TOML (what the run file stores in ``config``); keys left
    at None (their default is derived from others) are omitted."""
    lines = []
    for key, value in asdict(scene).items():
        if value is None:
            continue
        if isinstance(value, bool):
            lines.append(f"{key} = {'true' if value else 'false'}")
        elif isinstance(value, str):
            lines.append(f"{key} = {toml_string(value)}")
        elif isinstance(value, float):
            lines.append(f"{key} = {value!r}")
        else:
            lines.append(f"{key} = {value}")
    return "\n".join(lines) + "\n"


def spec_of(scene, spec_cls):
    """The experiment's spec of a fault scene: every field of ``spec_cls`` that the scene
    has, by name, and the contact law (``scene.czm``); the spec's other fields keep their
    defaults.  One mapping for every scene kind: a key added to both is carried over."""
    names = {f.name for f in fields(scene)}
    given = {f.name: getattr(scene, f.name) for f in fields(spec_cls) if f.name in names}
    return spec_cls(**given, czm=scene.czm)
