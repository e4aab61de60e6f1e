"""Labquake's QuakeML layout: names, column encoding and catalogue metadata.

What the ObsPy path (:mod:`._quakeml_obspy`), the direct writer (:mod:`._quakeml_write`)
and the direct reader (:mod:`._quakeml_read`) share, so that every direction encodes and
decodes a table identically: the namespace and fixed texts of the layout, exact
nanosecond times, one value's text by column kind (and back), the checks and derived
values of a table to be written (:func:`_prepare`), and the table rebuilt from the
catalogue's ``lq:`` metadata (:func:`_metadata`, :func:`_assemble`).  The layout itself is
described in :mod:`labquake.catalog.quakeml`.
"""

from __future__ import annotations

import json
import re
from fractions import Fraction
from typing import NamedTuple

import numpy as np
import pandas as pd

from labquake.data_schema.catalog_io import jsonable as _jsonable
from labquake.data_schema.run import DEFAULT_TIME_ORIGIN, ISO_INSTANT

NAMESPACE = "urn:labquake:catalog:1"
"""XML namespace of the labquake custom elements (prefix ``lq``)."""

REFERENCE_SYSTEM_ID = "smi:labquake/reference-system/fault-line"
"""Origin reference system: lab Cartesian coordinate along the fault, metres."""

_BED_NS = "http://quakeml.org/xmlns/bed/1.2"
_Q_NS = "http://quakeml.org/xmlns/quakeml/1.2"
_QUAKEML_ROOT = f"{{{_Q_NS}}}quakeml"
_EVENT_TYPE = "other event"
_METHOD_ID = "smi:labquake/method/detect_events"
_CATALOG_DESCRIPTION = "labquake laboratory-earthquake catalogue"
_COORDINATES_NOTE = (
    "labquake laboratory catalogue. Positions are lab Cartesian coordinates along the "
    "fault in metres (lq:x_hypo, lq:x_min, lq:x_max, reference system "
    f"{REFERENCE_SYSTEM_ID}); origin latitude/longitude are placeholders (0). Origin time "
    "is lq time_origin + t_hypo. Every catalogue column is an lq: element of the event "
    f"(namespace {NAMESPACE}) with its dtype and units."
)
_ISO = ISO_INSTANT  # the run schema's definition of a time_origin


def _iso_to_ns(text: str, what: str) -> int:
    """Nanoseconds since 1970 of an ISO-8601 instant, every fractional digit kept."""
    from obspy import UTCDateTime

    match = _ISO.match(str(text).strip())
    if match is None:
        raise ValueError(
            f"{what}={text!r} is not an ISO-8601 instant like '2024-01-01T00:00:00.5Z'"
        )
    whole, frac, zone = match.groups()
    base = UTCDateTime(whole + (zone or "Z"))._ns
    if frac:
        base += round(Fraction(int(frac), 10 ** len(frac)) * 10**9)
    return base


def _seconds_to_ns(t: float) -> int:
    """Exact float seconds → nearest integer nanoseconds (no binary rounding on the way)."""
    return round(Fraction(float(t)) * 10**9)


def _kind(series: pd.Series, name: str, who: str = "to_obspy") -> str:
    kind = series.dtype.kind
    if kind in "fiub":
        return kind
    if kind in "OSU" or isinstance(series.dtype, pd.StringDtype):
        return "s"
    raise ValueError(
        f"{who}: column {name!r} has dtype {series.dtype}; expected float, integer, bool "
        "or string columns"
    )


def _encode(value, kind: str):
    """Text of one value; None for a missing (null) value."""
    if kind == "f":
        return repr(float(value))
    if pd.isna(value):
        return None
    if kind in "iu":
        return str(int(value))
    if kind == "b":
        return "true" if bool(value) else "false"
    return str(value)


def _decode(values: list, kind: str, dtype: str) -> pd.Series:
    if kind == "f":
        data = [np.nan if v is None else float(v) for v in values]
    elif kind in "iu":
        data = [None if v is None else int(v) for v in values]
    elif kind == "b":
        data = [None if v is None else v == "true" for v in values]
    else:
        data = list(values)
    try:
        return pd.Series(data, dtype=dtype)
    except (TypeError, ValueError):
        return pd.Series(data)


def _time_origin(events: pd.DataFrame, attrs) -> str:
    for source in (attrs or {}, events.attrs):
        if source.get("time_origin") is not None:
            return str(source["time_origin"])
    return DEFAULT_TIME_ORIGIN


def _tag(events: pd.DataFrame, attrs) -> str:
    merged = {**events.attrs, **(attrs or {})}
    raw = str(merged.get("scene") or merged.get("source") or "run")
    return re.sub(r"[^\w.\-]", "_", raw)[:64] or "run"


class _Prepared(NamedTuple):
    """What :func:`to_obspy` and the direct writer derive from a table, identically."""

    time_origin: str
    t0_ns: int
    columns: list  # [{"name", "kind", "dtype", "units"}], the lq:columns JSON
    prefix: str  # resource-identifier prefix, smi:labquake/<tag>
    t_hypo: np.ndarray
    ids: np.ndarray  # event keys of the resource identifiers
    data: dict  # column name -> ndarray (events[name].to_numpy())
    catalog_extra: list  # [(name, text)] of the catalogue's lq: elements, in order


def _prepare(events: pd.DataFrame, attrs, who: str) -> _Prepared:
    if not isinstance(events, pd.DataFrame):
        raise TypeError(f"{who}: events must be a pandas.DataFrame; got {type(events).__name__}")
    if attrs is not None and not hasattr(attrs, "get"):
        raise TypeError(f"{who}: attrs must be a mapping; got {type(attrs).__name__}")
    if "t_hypo" not in events.columns:
        raise ValueError(f"{who}: the catalogue has no column 't_hypo' (origin time)")
    t_hypo = events["t_hypo"].to_numpy(dtype=np.float64)
    if not np.all(np.isfinite(t_hypo)):
        row = int(np.flatnonzero(~np.isfinite(t_hypo))[0])
        raise ValueError(f"{who}: 't_hypo' is {float(t_hypo[row])!r} at row {row}; expected finite")
    if len(set(map(str, events.columns))) != events.shape[1]:
        raise ValueError(f"{who}: column names must be unique strings")
    time_origin = _time_origin(events, attrs)
    t0_ns = _iso_to_ns(time_origin, "time_origin")
    units = dict(events.attrs.get("units", {}) or {})
    columns = []
    for name in events.columns:
        name = str(name)
        if not re.fullmatch(r"[A-Za-z_][\w.\-]*", name):
            raise ValueError(f"{who}: column name {name!r} is not a valid XML element name")
        kind = _kind(events[name], name, who)
        columns.append(
            {"name": name, "kind": kind, "dtype": str(events[name].dtype), "units": units.get(name)}
        )
    ids = events["event_id"].to_numpy() if "event_id" in events.columns else np.arange(len(events))
    data = {c["name"]: events[c["name"]].to_numpy() for c in columns}
    extra = [
        ("time_origin", time_origin),
        ("columns", json.dumps(columns)),
        ("attrs", json.dumps(_jsonable(dict(events.attrs)))),
    ]
    if attrs is not None:
        extra.append(("run_attrs", json.dumps(_jsonable(dict(attrs)))))
    prefix = f"smi:labquake/{_tag(events, attrs)}"
    return _Prepared(time_origin, t0_ns, columns, prefix, t_hypo, ids, data, extra)


def _metadata(text_of, who: str):
    """Column list, attrs, run attrs and time origin [ns] from the catalogue's lq: texts.

    ``text_of(name)`` is the text of the catalogue's ``lq:<name>`` (None when absent).
    """
    try:
        columns = json.loads(text_of("columns"))
        attrs = json.loads(text_of("attrs")) if text_of("attrs") is not None else {}
        run = json.loads(text_of("run_attrs")) if text_of("run_attrs") is not None else {}
        if not isinstance(columns, list) or not all(
            isinstance(c, dict) and {"name", "kind", "dtype"} <= set(c) for c in columns
        ):
            raise ValueError("lq:columns is not a list of {name, kind, dtype}")
        if not isinstance(attrs, dict) or not isinstance(run, dict):
            raise ValueError("lq:attrs and lq:run_attrs must be JSON objects")
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(
            f"{who}: the catalogue's lq:columns/lq:attrs are corrupt ({exc})"
        ) from None
    time_origin = text_of("time_origin")
    t0_ns = _iso_to_ns(DEFAULT_TIME_ORIGIN if time_origin is None else time_origin, "time_origin")
    return columns, attrs, run, t0_ns


def _assemble(meta, values_of) -> pd.DataFrame:
    """The table from :func:`_metadata` and ``values_of(column) -> [text or None]``."""
    columns, attrs, run, _ = meta
    out = {c["name"]: _decode(values_of(c), c["kind"], c["dtype"]) for c in columns}
    df = pd.DataFrame(out, columns=[c["name"] for c in columns])
    df.attrs = attrs
    for key, value in run.items():
        df.attrs.setdefault(key, value)
    return df


def _floats(data: dict, name: str, a: int, b: int) -> list:
    """Column ``name`` of rows ``a:b`` as floats; NaN where the table lacks the column."""
    return [float(v) for v in data[name][a:b]] if name in data else [float("nan")] * (b - a)


def _stf_duration(data: dict, row: int) -> float | None:
    """Source-time-function duration [s] of an event that has a moment; None for none.

    Call only for events with a finite moment: elsewhere the duration is never read, so a
    duration column may hold anything there.
    """
    if "duration" not in data:
        return None
    duration = float(data["duration"][row])
    return duration if np.isfinite(duration) and duration >= 0 else None
