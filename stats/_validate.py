"""Argument checks shared by the estimators: every message names the argument and the value."""

from __future__ import annotations

import math

import numpy as np


def as_float_array(
    name: str, values, ndim: int | None = 1, allow_nan: bool = False, decimal: bool = False
) -> np.ndarray:
    """Return ``values`` as a contiguous float64 array, checking dimension and finiteness.

    With ``decimal``, float32/float16 input is widened through its shortest decimal text
    (``np.float32(1.1)`` becomes 1.1, not 1.100000023841858): magnitudes binned to a decimal
    grid and stored in single precision stay on their grid.

    Raises
    ------
    ValueError
        Naming ``name`` when the array has the wrong number of dimensions or non-finite
        entries (NaN allowed with ``allow_nan``; infinities never are).
    """
    try:
        raw = np.asarray(values)
        if decimal and raw.dtype.kind == "f" and raw.dtype.itemsize < 8:
            raw = raw.astype(str)
        a = np.asarray(raw, dtype=np.float64, order="C")
    except (TypeError, ValueError) as exc:
        raise ValueError(
            f"{name} must be an array of numbers; got {type(values).__name__}"
        ) from exc
    if ndim is not None and a.ndim != ndim:
        raise ValueError(f"{name} must be {ndim}-dimensional; got shape {a.shape}")
    bad = np.isinf(a) if allow_nan else ~np.isfinite(a)
    if bad.any():
        i = np.flatnonzero(bad.ravel())[0]
        raise ValueError(
            f"{name} must be finite{' (NaN allowed)' if allow_nan else ''}; "
            f"entry {i} is {a.ravel()[i]!r}"
        )
    return a


def as_scalar(name: str, value, minimum: float | None = None, strict: bool = False) -> float:
    """Return ``value`` as a finite float, optionally bounded below (``> minimum`` if strict)."""
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a number; got {value!r}") from exc
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite; got {v!r}")
    if minimum is not None and (v <= minimum if strict else v < minimum):
        op = ">" if strict else ">="
        raise ValueError(f"{name} must be {op} {minimum}; got {v!r}")
    return v


def check_choice(name: str, value, choices) -> str:
    """Return ``value`` if it is one of ``choices``, else raise naming the valid ones."""
    if value not in choices:
        raise ValueError(f"{name} must be one of {tuple(choices)}; got {value!r}")
    return value


def rng_from(seed) -> np.random.Generator:
    """A Generator from a seed, an existing Generator, or None (fresh entropy)."""
    if isinstance(seed, np.random.Generator):
        return seed
    return np.random.default_rng(seed)


def as_paired_arrays(x, y) -> tuple[np.ndarray, np.ndarray]:
    """``x`` and ``y`` as float64 arrays of one shape (NaN allowed), for paired fits."""
    x = as_float_array("x", x, allow_nan=True)
    y = as_float_array("y", y, allow_nan=True)
    if x.shape != y.shape:
        raise ValueError(f"x has shape {x.shape} and y {y.shape}; expected equal shapes")
    return x, y
