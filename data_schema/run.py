"""The labquake run file (contract v1): a netCDF-4/HDF5 file read and written with h5netcdf.

Root group: fault kinematics on ``(time, x)``; groups ``history``, ``interface`` and
``grains``.  :func:`validate_run` checks a Dataset against the schema, :func:`write_run`
writes one (chunked, compressed, ``.partial`` then rename), :func:`open_run` opens one lazily
and validates it.  Written files open with ``xarray.open_dataset(path, engine="h5netcdf")``
without labquake installed.
"""

from __future__ import annotations

import os
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr

from labquake._paths import replacing, run_file_lock

from .errors import MissingGroupError, SchemaError

SCHEMA_VERSION = "1"
DEFAULT_TIME_ORIGIN = "1970-01-01T00:00:00Z"
GROUPS = ("history", "interface", "grains")


@dataclass(frozen=True)
class Var:
    """Schema of one variable: dims, canonical unit, meaning, and whether it must exist."""

    dims: tuple[str, ...]
    units: str
    long_name: str
    required: bool = False
    kinds: str = "f"  # numpy dtype kinds accepted (float32/float64 for "f")


# Unit spellings accepted on input; the writer always writes the canonical (first) form.
_UNIT_ALIASES = {
    "m/s": {"m/s", "m s-1", "m.s-1", "m s^-1"},
    "1/s": {"1/s", "s-1", "s^-1"},
    "N m": {"N m", "N.m", "N·m", "N*m"},
    "J/m": {"J/m", "J m-1", "J.m-1"},
    "kg/m3": {"kg/m3", "kg m-3", "kg/m^3"},
    "1": {"1", ""},
}


def _same_unit(found: str, expected: str) -> bool:
    return found == expected or found in _UNIT_ALIASES.get(expected, ())


ROOT_VARIABLES: dict[str, Var] = {
    "time": Var(("time",), "s", "time since the start of the run", True),
    "x": Var(("x",), "m", "along-fault position of the station", True),
    "slip_rate": Var(
        ("time", "x"), "m/s", "fault-parallel slip rate (upper minus lower side)", True
    ),
    "slip": Var(("time", "x"), "m", "cumulative fault slip"),
    "shear_stress": Var(("time", "x"), "Pa", "shear stress sigma_nt on the fault"),
    "normal_stress": Var(
        ("time", "x"), "Pa", "normal stress sigma_nn on the fault (compression > 0)"
    ),
}

_ENERGY = {
    "kinetic_energy": "kinetic energy per width",
    "strain_energy": "elastic strain energy per width",
    "damping_work": "work of damping forces per width",
    "damage_work": "work dissipated by damage (fracture) per width",
    "external_work": "work of the boundaries per width",
}

GROUP_VARIABLES: dict[str, dict[str, Var]] = {
    "history": {
        "time": Var(("time",), "s", "time since the start of the run", True),
        "sigma1": Var(("time",), "Pa", "axial stress"),
        "sigma3": Var(("time",), "Pa", "confining stress"),
        "axial_strain": Var(("time",), "1", "axial strain"),
        "friction_apparent": Var(
            ("time",), "1", "apparent friction from sigma1, sigma3 (Eqs. 1-3)"
        ),
        "friction_fault": Var(("time",), "1", "fault friction from fault stresses (Eq. 6)"),
        **{name: Var(("time",), "J/m", long) for name, long in _ENERGY.items()},
        # read by the catalogue and the statistics (the loading stage's start, the
        # direct-shear scene's applied stresses, wear)
        "stage": Var(("time",), "1", "loading stage (0 confinement, 1 loading)", kinds="fiub"),
        "broken_fraction": Var(("time",), "1", "fraction of the initial bonds broken"),
        "fault_angle": Var(("time",), "deg", "monitored fault angle"),
        "shear_stress_applied": Var(("time",), "Pa", "applied shear stress"),
        "normal_stress_applied": Var(("time",), "Pa", "applied normal stress"),
        "load_point_displacement": Var(("time",), "m", "travel of the load point"),
    },
    "interface": {
        "snapshot_time": Var(("snapshot",), "s", "time of the snapshot", True),
        "z": Var(("z",), "m", "fault-normal position, 0 at the fault plane", True),
        "damage_profile": Var(("snapshot", "z"), "1", "along-fault averaged relative damage"),
        "shear_rate_profile": Var(("snapshot", "z"), "1/s", "time-averaged shear rate"),
        "axial_strain": Var(("snapshot",), "1", "axial strain at the snapshot"),
        "mean_slip": Var(("snapshot",), "m", "mean fault slip at the snapshot"),
    },
    "grains": {
        "snapshot_time": Var(("snapshot",), "s", "time of the snapshot", True),
        "x": Var(("snapshot", "grain"), "m", "grain centroid x"),
        "y": Var(("snapshot", "grain"), "m", "grain centroid y"),
        "damage": Var(("snapshot", "grain"), "1", "grain relative damage"),
    },
}

ROOT_ATTRS_REQUIRED = ("schema_version", "source", "shear_modulus", "out_of_plane_width")
_POSITIVE_ATTRS = ("shear_modulus", "out_of_plane_width", "density", "fault_length",
                   "p_wave_speed", "s_wave_speed")  # fmt: skip
_NON_NEGATIVE_ATTRS = ("sigma3", "loading_velocity")
# what a laboratory sample's are, from soft analogue gels to the stiffest rocks: outside, a
# value in another unit (GPa or MPa given as Pa, g/cm3 as kg/m3) is warned about
_PLAUSIBLE_ATTRS = {
    "shear_modulus": (1e3, 1e12, "Pa", "any solid sample's shear modulus"),
    "density": (100.0, 3e4, "kg/m3", "any solid sample's density"),
    "p_wave_speed": (10.0, 2e4, "m/s", "any solid sample's P-wave speed"),
    "s_wave_speed": (5.0, 2e4, "m/s", "any solid sample's S-wave speed"),
    "out_of_plane_width": (1e-5, 2.0, "m", "a laboratory sample's thickness"),
}


# what a value in another unit changes, in the warning of _PLAUSIBLE_ATTRS
_SCALES_WITH = {
    "shear_modulus": "The moments, magnitudes and energies scale with it",
    "out_of_plane_width": "The moments, magnitudes and energies scale with it",
    "density": "The wave speeds derived from it, and the rupture speeds' limit, change",
    "p_wave_speed": "The rupture speeds above it are reported unresolved",
    "s_wave_speed": "The rupture speeds are compared with it",
}


def _fail(msg: str):
    raise SchemaError(msg)


def _check_var(ds: xr.Dataset, name: str, spec: Var, where: str) -> None:
    v = ds[name]
    if tuple(v.dims) != spec.dims:
        _fail(f"{where}variable {name!r} has dims {tuple(v.dims)}; expected {spec.dims}")
    if v.dtype.kind not in spec.kinds or (v.dtype.kind == "f" and v.dtype.itemsize < 4):
        # (float16 holds 3 significant digits: a slip rate of 1.0005 m/s is 1.0)
        expected = "float32 or float64" + ("" if spec.kinds == "f" else ", an integer or bool")
        _fail(f"{where}variable {name!r} has dtype {v.dtype}; expected {expected}")
    units = v.attrs.get("units")
    if units is None:
        _fail(f"{where}variable {name!r} has no 'units' attribute; expected {spec.units!r}")
    if not _same_unit(str(units), spec.units):
        _fail(f"{where}variable {name!r} has units {units!r}; expected {spec.units!r}")


def _check_coordinate(ds: xr.Dataset, name: str, where: str, strictly_increasing: bool) -> None:
    values = np.asarray(ds[name].values, dtype=np.float64)
    if not np.all(np.isfinite(values)):
        i = int(np.flatnonzero(~np.isfinite(values))[0])
        _fail(f"{where}coordinate {name!r} has non-finite value {float(values[i])!r} at index {i}")
    if strictly_increasing and values.size > 1:
        step = np.diff(values)
        if np.any(step <= 0):
            i = int(np.flatnonzero(step <= 0)[0])
            _fail(
                f"{where}coordinate {name!r} is not strictly increasing: "
                f"{name}[{i}]={float(values[i])!r} then {name}[{i + 1}]={float(values[i + 1])!r}"
            )


def _check_common(ds: xr.Dataset, where: str) -> None:
    for name, v in ds.variables.items():
        for key in ("units", "long_name"):
            if key not in v.attrs:
                _fail(f"{where}variable {name!r} has no {key!r} attribute (CF convention)")


def validate_run(ds: xr.Dataset, group: str | None = None) -> None:
    """Check that a Dataset follows the run-file schema.

    Parameters
    ----------
    ds : xarray.Dataset
        The root group (``group=None``) or one of the groups ``history``, ``interface``,
        ``grains``.
    group : str, optional
        Which schema to apply.

    Raises
    ------
    SchemaError
        The message names the variable or attribute, the value found and what was expected.

    Notes
    -----
    The root group of a run without a fault (the triaxial calibration) has neither ``x``
    nor ``slip_rate``; it is valid, and :func:`labquake.catalog.detect_events` refuses it.
    Variables beyond the schema are allowed but must carry ``units`` and ``long_name``.
    """
    if not isinstance(ds, xr.Dataset):
        _fail(f"expected an xarray.Dataset; got {type(ds).__name__}")
    if group is None:
        _validate_root(ds)
        return
    if group not in GROUP_VARIABLES:
        _fail(f"unknown group {group!r}; expected one of {GROUPS}")
    where = f"group {group!r}: "
    _check_common(ds, where)
    for name, spec in GROUP_VARIABLES[group].items():
        if name not in ds.variables:
            if spec.required:
                _fail(f"{where}required variable {name!r} is missing")
            continue
        _check_var(ds, name, spec, where)
    first = "time" if group == "history" else "snapshot_time"
    _check_coordinate(ds, first, where, strictly_increasing=True)
    if group == "interface":
        _check_coordinate(ds, "z", where, strictly_increasing=True)


def _validate_root(ds: xr.Dataset) -> None:
    where = ""
    for key in ROOT_ATTRS_REQUIRED:
        if key not in ds.attrs:
            _fail(f"required attribute {key!r} is missing")
    if str(ds.attrs["schema_version"]) != SCHEMA_VERSION:
        _fail(
            f"attribute 'schema_version' is {ds.attrs['schema_version']!r}; "
            f"expected {SCHEMA_VERSION!r}"
        )
    for key in _POSITIVE_ATTRS:
        if key in ds.attrs:
            value = ds.attrs[key]
            try:
                ok = float(value) > 0 and np.isfinite(float(value))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                _fail(f"attribute {key!r} is {value!r}; expected a positive finite number [SI]")
    for key in _NON_NEGATIVE_ATTRS:
        if key in ds.attrs:
            value = ds.attrs[key]
            try:
                ok = float(value) >= 0 and np.isfinite(float(value))
            except (TypeError, ValueError):
                ok = False
            if not ok:
                _fail(f"attribute {key!r} is {value!r}; expected a finite number >= 0 [SI]")
    if "fault_angle_deg" in ds.attrs:  # (Eqs. 1-3 of the friction; 0: a direct-shear fault)
        value = ds.attrs["fault_angle_deg"]
        try:
            angle = float(value)
        except (TypeError, ValueError):
            angle = np.nan
        if not 0.0 <= angle < 90.0:
            _fail(f"attribute 'fault_angle_deg' is {value!r}; expected the fault's angle to "
                  "the horizontal (the σ3 axis), 0 <= θ < 90 [deg]")  # fmt: skip
        if 0.0 < angle < 1.6:
            warnings.warn(f"validate_run: attribute 'fault_angle_deg' is {angle!r} deg: is it "
                          f"in radians ({np.degrees(angle):.4g} deg)?", UserWarning,
                          stacklevel=3)  # fmt: skip
    for key, (low, high, unit, what) in _PLAUSIBLE_ATTRS.items():
        if key in ds.attrs and not low <= float(ds.attrs[key]) <= high:
            warnings.warn(
                f"validate_run: attribute {key!r} is {float(ds.attrs[key])!r} {unit}, outside "
                f"{what} ({low:g} to {high:g} {unit}): is it in another unit? "
                f"{_SCALES_WITH.get(key, _SCALES_WITH['shear_modulus'])}", UserWarning,
                stacklevel=3,
            )  # fmt: skip
    if "time_origin" in ds.attrs:
        parse_time_origin(ds.attrs["time_origin"])
    _check_common(ds, where)
    has_fault = "x" in ds.dims or "slip_rate" in ds.variables
    if not has_fault:
        for name in ("slip", "shear_stress", "normal_stress"):
            if name in ds.variables:
                _fail(f"variable {name!r} is present but the fault ('x', 'slip_rate') is not")
        if "time" in ds.variables:  # (a root group's time is the fault record's time)
            _check_var(ds, "time", ROOT_VARIABLES["time"], where)
            _check_coordinate(ds, "time", where, strictly_increasing=True)
        return
    for name, spec in ROOT_VARIABLES.items():
        if name not in ds.variables:
            if spec.required:
                _fail(f"required variable {name!r} is missing")
            continue
        _check_var(ds, name, spec, where)
    _check_coordinate(ds, "time", where, strictly_increasing=True)
    _check_coordinate(ds, "x", where, strictly_increasing=True)


# An ISO-8601 instant: date, 'T', time, optional fraction (any number of digits), optional
# zone (Z or ±hh[:]mm; none means UTC).  Relative words ("now") and dates alone are refused.
ISO_INSTANT = re.compile(r"^(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d)(?:\.(\d+))?(Z|[+-]\d\d:?\d\d)?$")


def parse_time_origin(value) -> pd.Timestamp:
    """Parse the ``time_origin`` attribute (ISO-8601 instant, UTC by default) to a Timestamp."""
    text = str(value).strip()
    try:
        if not ISO_INSTANT.match(text):
            raise ValueError(text)
        ts = pd.Timestamp(text)
    except (ValueError, TypeError) as exc:
        raise SchemaError(
            f"attribute 'time_origin' is {value!r}; expected an ISO-8601 UTC instant "
            f"such as {DEFAULT_TIME_ORIGIN!r}"
        ) from exc
    if ts.tzinfo is None:
        ts = ts.tz_localize("UTC")
    return ts.tz_convert("UTC")


def _encoding(ds: xr.Dataset, compression, compression_level: int, chunk_bytes: int) -> dict:
    enc = {}
    for name, v in ds.variables.items():
        if v.dtype.kind not in "fiub" or v.ndim == 0:
            continue
        shape = v.shape
        if 0 in shape:
            continue
        # Chunk whole rows of the trailing dimensions and enough leading rows to reach
        # ~chunk_bytes: the catalogue reads time blocks of every station.
        row = int(np.prod(shape[1:])) * v.dtype.itemsize if v.ndim > 1 else v.dtype.itemsize
        lead = max(1, min(shape[0], chunk_bytes // max(row, 1)))
        chunks = (lead, *shape[1:])
        enc[name] = {"chunksizes": chunks}
        if compression == "gzip":
            enc[name].update(compression="gzip", compression_opts=compression_level, shuffle=True)
        elif compression == "lzf":
            enc[name].update(compression="lzf", shuffle=True)
    return enc


def _read_from(ds: xr.Dataset, path: Path) -> str | None:
    """What of ``ds`` was read from the file at ``path``: "the dataset" or "variable NAME",
    else None.  The Dataset's ``encoding["source"]`` is lost by ``xr.merge``, ``xr.concat``
    and ``Dataset(...)``; each variable read from a file keeps its own."""
    if not path.exists():
        return None
    seen = {}
    candidates = [("the dataset", getattr(ds, "encoding", {}).get("source"))]
    candidates += [(f"variable {k!r}", v.encoding.get("source")) for k, v in ds.variables.items()]
    for what, source in candidates:
        if not source:
            continue
        if source not in seen:
            seen[source] = Path(source).exists() and os.path.samefile(source, path)
        if seen[source]:
            return what
    return None


def _refuse_simulation(path: Path) -> None:
    """``FileExistsError`` where ``path`` holds a simulation's run file."""
    if not path.is_file():
        return
    try:
        import h5py

        with h5py.File(path, "r") as f:
            source, status = f.attrs.get("source", ""), f.attrs.get("status", "")
    except OSError:
        return  # (not HDF5: not a run file)
    source = source.decode() if isinstance(source, bytes) else str(source)
    status = status.decode() if isinstance(status, bytes) else str(status)
    if source == "labquake.solver":
        raise FileExistsError(
            f"{str(path)!r} holds a simulation's run file (status {status or 'none'!r}); "
            "write_run replaces one only with overwrite=True: write elsewhere, or pass it"
        )


def write_run(
    ds: xr.Dataset,
    path,
    groups: dict[str, xr.Dataset] | None = None,
    *,
    compression: str | None = "gzip",
    compression_level: int = 4,
    chunk_bytes: int = 1 << 20,
    validate: bool = True,
    overwrite: bool = False,
) -> None:
    """Write a run file (root Dataset plus optional groups).

    Parameters
    ----------
    ds : xarray.Dataset
        Root group (fault kinematics and run attributes).
    path : str or os.PathLike
        Destination; the file is written under a name of its own beside it
        (``NAME.<pid>-<hex>.partial``) and renamed when complete, so a crash never leaves a
        half-written file under the final name and two writers never share one.  Not the
        file ``ds`` or any of its variables (or a group's) was read from (the file's other
        groups would be lost): refused.
    groups : dict of str to xarray.Dataset, optional
        ``{"history": ..., "interface": ..., "grains": ...}``.
    compression : {"gzip", "lzf", None}
        HDF5 filter.  gzip (default) is read by every netCDF-4 tool; lzf (h5py's built-in
        filter) decompresses about twice as fast but only h5py-based readers (xarray with
        h5netcdf, h5py) can read it; None stores raw chunks.
    compression_level : int
        gzip level (0-9); chunks are about ``chunk_bytes`` and span whole rows.
    validate : bool
        Validate every group before writing (default True).
    overwrite : bool
        An existing file at ``path`` is replaced (as ``Dataset.to_netcdf`` does) unless it
        is a simulation's run file (root attribute ``source = "labquake.solver"``: hours of
        computing, perhaps resumable): that one only with ``overwrite=True``.  A file that
        another process is writing (``labquake simulate``, another ``write_run``: its lock
        ``PATH.lock`` held) is never replaced.

    Raises
    ------
    SchemaError
        A Dataset that breaks the schema; ``path`` a file the data were read from.
    FileExistsError
        ``path`` a simulation's run file and not ``overwrite``.
    ValueError
        ``path`` being written by another process.
    """
    folder = Path(path).parent
    if not folder.is_dir():
        raise FileNotFoundError(f"write_run: the folder {str(folder)!r} of {str(path)!r} does "
                                "not exist")  # fmt: skip
    with run_file_lock(path, "write_run"):
        _write_run(ds, path, groups, compression=compression,
                   compression_level=compression_level, chunk_bytes=chunk_bytes,
                   validate=validate, overwrite=overwrite)  # fmt: skip


def _write_run(ds, path, groups=None, *, compression="gzip", compression_level=4,
               chunk_bytes=1 << 20, validate=True, overwrite=False) -> None:  # fmt: skip
    """:func:`write_run` for a writer that holds the file's lock already."""
    path = Path(path)
    groups = dict(groups or {})
    for given in (ds, *groups.values()):
        source = _read_from(given, path)
        if source is not None:
            _fail(f"path {str(path)!r} is the file {source} was read from: writing it "
                  "there would replace that file with what is passed (its other groups "
                  "lost); write it elsewhere")  # fmt: skip
    if compression not in ("gzip", "lzf", None):
        _fail(f"compression is {compression!r}; expected 'gzip', 'lzf' or None")
    if not overwrite:
        _refuse_simulation(path)
    unknown = set(groups) - set(GROUPS)
    if unknown:
        _fail(f"unknown group(s) {sorted(unknown)}; expected some of {GROUPS}")
    ds = ds.copy()
    ds.attrs.setdefault("schema_version", SCHEMA_VERSION)
    if validate:
        validate_run(ds)
        for name, g in groups.items():
            validate_run(g, group=name)
    with replacing(path) as partial:
        ds.to_netcdf(
            partial,
            engine="h5netcdf",
            mode="w",
            encoding=_encoding(ds, compression, compression_level, chunk_bytes),
        )
        for name, g in groups.items():
            g.to_netcdf(
                partial,
                engine="h5netcdf",
                mode="a",
                group=name,
                encoding=_encoding(g, compression, compression_level, chunk_bytes),
            )


def open_run(path, group: str | None = None, *, chunks=None, validate: bool = True) -> xr.Dataset:
    """Open a run file (lazily) and validate it.

    Parameters
    ----------
    path : str or os.PathLike
        A labquake run file.
    group : str, optional
        ``None`` for the root group (fault kinematics), or ``"history"``, ``"interface"``,
        ``"grains"``.
    chunks : optional
        Passed to :func:`xarray.open_dataset` (Dask chunks); by default data stay on disk
        until accessed.

    Returns
    -------
    xarray.Dataset
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    if group is not None and group not in GROUPS:
        _fail(f"unknown group {group!r}; expected one of {GROUPS}")
    try:
        ds = xr.open_dataset(path, engine="h5netcdf", group=group, chunks=chunks)
    except OSError as exc:
        if group is not None and "not found" in str(exc).lower():
            raise MissingGroupError(f"run file {str(path)!r} has no group {group!r}") from exc
        raise SchemaError(f"{str(path)!r} is not a readable netCDF-4/HDF5 run file: {exc}") from exc
    if validate:
        try:
            validate_run(ds, group=group)
        except SchemaError as exc:
            ds.close()
            raise SchemaError(f"{path.name}: {exc}") from None
    return ds


def time_weights(t: np.ndarray) -> np.ndarray:
    """Tributary durations (or lengths) of samples: half-way to each neighbour, clipped at the ends.

    Parameters
    ----------
    t : ndarray of shape (n,)
        Strictly increasing sample times (or station positions).

    Returns
    -------
    ndarray of shape (n,)
        ``w[i] = (t[i+1] - t[i-1]) / 2`` inside, ``(t[1] - t[0]) / 2`` and
        ``(t[-1] - t[-2]) / 2`` at the ends; a single sample has weight 0.
    """
    t = np.asarray(t, dtype=np.float64)
    w = np.zeros_like(t)
    if t.size < 2:
        return w
    d = np.diff(t)
    w[:-1] += 0.5 * d
    w[1:] += 0.5 * d
    return w
