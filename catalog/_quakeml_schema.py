"""Labquake's QuakeML layout: names, column encoding and catalogue metadata.

What the ObsPy path (:mod:`._quakeml_obspy`), the direct writer (:mod:`._quakeml_write`)
and the direct reader (:mod:`._quakeml_read`) share, so that every direction encodes and
decodes a table identically: the namespace and fixed texts of the layout, exact
nanosecond times, one value's text by column kind (and back), the checks and derived
values of a table to be written (:func:`_prepare`, with the standard QuakeML fields that
columns such as ``latitude``, ``magnitude_type`` or ``resource_id`` carry), and the table
rebuilt from the catalogue's ``lq:`` metadata (:func:`_metadata`, :func:`_assemble`), and
the handle (:class:`KeptCatalog`, ``attrs["obspy_catalog"]``) that keeps beside a table the
ObsPy catalogue it was read from.  The layout itself is described in
:mod:`labquake.catalog.quakeml`.
"""

from __future__ import annotations

import json
import math
import re
import warnings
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
_GEO_CATALOG_DESCRIPTION = "catalogue written by labquake"
_GEO_COORDINATES_NOTE = (
    "labquake catalogue with geographic origins. Positions are WGS84 latitude and longitude "
    "in degrees and depth in metres below sea level (lq:latitude, lq:longitude, lq:depth). "
    "Origin time is lq:origin_time_ns, nanoseconds since 1970-01-01T00:00:00Z, and equals "
    "lq time_origin + t_hypo. Every catalogue column is an lq: element of the event "
    f"(namespace {NAMESPACE}) with its dtype and units."
)
_ISO = ISO_INSTANT  # the run schema's definition of a time_origin

KEPT_ATTR = "obspy_catalog"
"""Key of ``attrs`` that holds the :class:`KeptCatalog` of a table read from QuakeML."""
# text of the catalogue's lq:layout in a file whose events are the kept ObsPy objects
# with the table written into them (read back through ObsPy, which keeps them again)
LAYOUT_KEPT = "kept"


class KeptCatalog(str):
    """The ObsPy ``Catalog`` that a table was read from, kept in ``attrs["obspy_catalog"]``.

    A handle, so that pandas, which deep-copies ``attrs`` into every frame and series it
    derives from a table (every column access, ``copy``, ``assign``, ``iloc``...), copies
    a reference and not the catalogue: ``copy.deepcopy`` returns the handle itself.  The
    catalogue (:attr:`catalog`) is therefore shared by every table derived from the one
    read, and nothing changes it in place: :func:`~labquake.catalog.write_quakeml`
    and :func:`~labquake.catalog.to_obspy` write the table into copies of its
    events, :func:`~labquake.catalog.rewrite_invalid_ids` makes a new handle.

    The handle is a ``str``, a sentence that says what it holds, so that whatever stores
    ``attrs`` as JSON (``write_catalog``'s CSV header and Parquet metadata, pandas'
    ``to_parquet``) stores that sentence and does not fail; such a file does not hold the
    catalogue, and the QuakeML writer ignores a plain string there.  Two handles are equal
    only if they are the same one (``pd.concat`` keeps ``attrs`` only where all inputs
    have equal ones); pickling keeps the catalogue.
    """

    def __new__(cls, catalog):
        text = (
            f"ObsPy catalogue of {len(catalog)} events ({catalog.resource_id}) kept in "
            "memory beside the table read from QuakeML; write_quakeml writes it, CSV and "
            "Parquet files do not hold it"
        )
        handle = super().__new__(cls, text)
        handle.catalog = catalog
        return handle

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self

    def __reduce__(self):
        return (KeptCatalog, (self.catalog,))

    def __eq__(self, other):
        return self is other

    def __ne__(self, other):
        return self is not other

    __hash__ = object.__hash__

    def __repr__(self) -> str:
        return f"<KeptCatalog: {self}>"


def _kept(events: pd.DataFrame, attrs=None):
    """The kept ObsPy ``Catalog`` of a table (``events.attrs``, else ``attrs``); None."""
    for source in (events.attrs, attrs or {}):
        handle = source.get(KEPT_ATTR) if hasattr(source, "get") else None
        if isinstance(handle, KeptCatalog):
            return handle.catalog
    return None


def _attrs_text(mapping) -> str:
    """``attrs`` as the JSON of ``lq:attrs``/``lq:run_attrs``, without the kept catalogue
    (written as the events themselves) nor a stale text of one (from CSV/Parquet)."""
    return json.dumps(_jsonable({k: v for k, v in dict(mapping).items() if k != KEPT_ATTR}))


# Resource identifiers that a column gives, by object, when the table has it (tables read
# from other tools' QuakeML do); the other standard fields are latitude, longitude, depth,
# origin_time_ns, magnitude_type and event_type
ID_COLUMNS = {
    "event": "resource_id",
    "origin": "origin_id",
    "magnitude": "magnitude_id",
    "focalmechanism": "focal_mechanism_id",
    "momenttensor": "moment_tensor_id",
}
_INT64_NS = (-(2**63) + 1, 2**63 - 1)  # the instants an int64 nanosecond count can hold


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
    geographic: bool  # latitude/longitude columns: geographic origins, no lab conventions
    origin_ns: list | None  # origin time of each row [ns since 1970] from origin_time_ns
    strings: dict  # text column of the standard fields -> [str or None] per row
    catalog_id: str  # publicID of the catalogue (eventParameters)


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
    _, first, counts = np.unique(ids, return_index=True, return_counts=True)
    if np.any(counts > 1):
        dup = ids[first[np.argmax(counts > 1)]].item()
        rows = np.flatnonzero(ids == dup).tolist()
        raise ValueError(
            f"{who}: event_id {dup!r} appears {len(rows)} times (rows {rows}); expected unique "
            "ids, which become the events' QuakeML publicIDs"
        )
    data = {c["name"]: events[c["name"]].to_numpy() for c in columns}
    extra = [
        ("time_origin", time_origin),
        ("columns", json.dumps(columns)),
        ("attrs", _attrs_text(events.attrs)),
    ]
    if attrs is not None:
        extra.append(("run_attrs", _attrs_text(attrs)))
    prefix = f"smi:labquake/{_tag(events, attrs)}"
    geographic = _check_positions(events, who)
    origin_ns = _origin_times(events, t0_ns, t_hypo, time_origin, who)
    strings = {
        name: _texts(events[name])
        for name in ("magnitude_type", "event_type", *ID_COLUMNS.values())
        if name in events.columns
    }
    if "event_type" in strings:
        _check_event_types(strings["event_type"], who)
    merged = {**events.attrs, **(attrs or {})}
    catalog_id = merged.get("catalog_resource_id")
    catalog_id = f"{prefix}/catalog" if catalog_id is None else str(catalog_id)
    return _Prepared(
        time_origin,
        t0_ns,
        columns,
        prefix,
        t_hypo,
        ids,
        data,
        extra,
        geographic,
        origin_ns,
        strings,
        catalog_id,
    )


def _texts(series: pd.Series) -> list:
    """The values of a text column as ``str``, None where missing."""
    return [None if _missing(v) else str(v) for v in series.to_numpy()]


def _missing(value) -> bool:
    try:
        return bool(pd.isna(value))
    except (TypeError, ValueError):
        return False


def _floats_of(events: pd.DataFrame, name: str, who: str) -> np.ndarray:
    values = events[name]
    if values.dtype.kind not in "fiu":
        raise ValueError(f"{who}: column {name!r} has dtype {values.dtype}; expected float")
    return values.to_numpy(dtype=np.float64)


def _check_positions(events: pd.DataFrame, who: str) -> bool:
    """Whether the origins are geographic (``latitude`` and ``longitude`` columns).

    Checks what QuakeML needs of them: both columns or neither, a latitude in [-90, 90]
    and a finite longitude, or NaN for a position not given (written as an empty
    element, as ObsPy writes it), and a depth that is finite or NaN (no depth).
    """
    have = [name for name in ("latitude", "longitude") if name in events.columns]
    if len(have) == 1:
        other = "longitude" if have == ["latitude"] else "latitude"
        raise ValueError(
            f"{who}: the catalogue has column {have[0]!r} but no {other!r}; expected both "
            "(geographic origins) or neither (lab along-fault positions)"
        )
    limits = {
        "latitude": (-90.0, 90.0, "in [-90, 90] degrees_north"),
        "longitude": (-math.inf, math.inf, "finite (degrees_east)"),
        "depth": (-math.inf, math.inf, "finite (m)"),
    }
    for name, (low, high, where) in limits.items():
        if name not in events.columns:
            continue
        values = _floats_of(events, name, who)
        bad = ~(np.isnan(values) | ((values >= low) & (values <= high) & np.isfinite(values)))
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ValueError(
                f"{who}: {name!r} is {float(values[row])!r} at row {row}; expected {where} "
                "or NaN (not given)"
            )
    return bool(have)


def _origin_times(events, t0_ns: int, t_hypo: np.ndarray, time_origin: str, who: str):
    """Exact origin times [ns] from an ``origin_time_ns`` column, checked against t_hypo.

    None when the table has no such column (origin time = time_origin + t_hypo).  Both
    must agree to within the float resolution of ``t_hypo`` (half its ulp) and 1 ns.
    """
    if "origin_time_ns" not in events.columns:
        return None
    column = events["origin_time_ns"]
    if column.dtype.kind not in "iu" or column.isna().any():
        raise ValueError(
            f"{who}: column 'origin_time_ns' has dtype {column.dtype}"
            + (" with missing values" if column.dtype.kind in "iu" else "")
            + "; expected int64 nanoseconds since 1970-01-01T00:00:00Z in every row"
        )
    ns = [int(v) for v in column.to_numpy()]
    derived = _ns_of(t0_ns, t_hypo)
    for row, (exact, approx, t) in enumerate(zip(ns, derived, t_hypo.tolist(), strict=True)):
        if abs(exact - approx) > math.ulp(t) * 5e8 + 1:
            raise ValueError(
                f"{who}: 'origin_time_ns' is {exact} at row {row} but time_origin + t_hypo "
                f"= {time_origin} + {t!r} s = {approx} ns; expected them to agree (within the "
                "float resolution of t_hypo): change both, or drop one of the columns"
            )
    return ns


def _check_event_types(values: list, who: str) -> None:
    from obspy.core.event.header import EventType

    allowed = set(EventType)
    for row, value in enumerate(values):
        if value is not None and value not in allowed:
            raise ValueError(
                f"{who}: 'event_type' is {value!r} at row {row}; expected a QuakeML event "
                "type (earthquake, explosion, quarry blast, other event, ...) or a missing "
                "value"
            )


def _ns_of(t0_ns: int, t_hypo: np.ndarray) -> list:
    """``t0_ns + _seconds_to_ns(t)`` for every ``t``, exactly (round half to even)."""
    out = []
    for t in t_hypo.tolist():
        num, den = t.as_integer_ratio()  # den is a power of two
        q, r = divmod(num * 10**9, den)
        if 2 * r > den or (2 * r == den and q & 1):
            q += 1
        out.append(t0_ns + q)
    return out


# how far an event's standard fields may be from its lq: values before a reader says so:
# ObsPy rewrites origin times to the microsecond; magnitudes and moments keep their digits
STANDARD_TIME_NS = 1000
STANDARD_MAGNITUDE = 1e-6
STANDARD_MOMENT_REL = 1e-9


def check_standard_fields(table: pd.DataFrame, t0_ns: int, origin_ns: list, magnitude: list,
                          moment: list, who: str, stacklevel: int) -> None:  # fmt: skip
    """Warn when the standard QuakeML fields of events (their origin times [ns since 1970],
    magnitudes and scalar moments, one per row, None where absent) disagree with the
    ``lq:`` values the table holds: another tool edited the file after labquake wrote it
    (ObsPy rewrites the standard fields, and keeps the ``lq:`` ones as they were)."""
    n = len(table)
    if n == 0 or not (len(origin_ns) == len(magnitude) == len(moment) == n):
        return
    if "origin_time_ns" in table.columns:
        lq_ns = [None if pd.isna(v) else int(v) for v in table["origin_time_ns"]]
    elif "t_hypo" in table.columns:
        t = table["t_hypo"].to_numpy(np.float64)
        ok = np.isfinite(t)
        ns = _ns_of(t0_ns, np.where(ok, t, 0.0))
        lq_ns = [v if good else None for v, good in zip(ns, ok.tolist(), strict=True)]
    else:
        lq_ns = [None] * n
    lq_mag = table["magnitude"].to_numpy(np.float64) if "magnitude" in table else np.full(n, np.nan)
    lq_m0 = table["moment"].to_numpy(np.float64) if "moment" in table else np.full(n, np.nan)
    found = []
    for i in range(n):
        why = []
        if origin_ns[i] is not None and lq_ns[i] is not None and \
                abs(origin_ns[i] - lq_ns[i]) > STANDARD_TIME_NS:  # fmt: skip
            why.append(f"origin time {(origin_ns[i] - lq_ns[i]) / 1e9:+.9g} s from its t_hypo")
        if magnitude[i] is not None and np.isfinite(lq_mag[i]) and \
                abs(magnitude[i] - lq_mag[i]) > STANDARD_MAGNITUDE:  # fmt: skip
            why.append(f"magnitude {magnitude[i]!r}, not {float(lq_mag[i])!r}")
        if moment[i] is not None and np.isfinite(lq_m0[i]) and \
                abs(moment[i] - lq_m0[i]) > STANDARD_MOMENT_REL * abs(lq_m0[i]):  # fmt: skip
            why.append(f"scalar moment {moment[i]!r} N m, not {float(lq_m0[i])!r}")
        if why:
            found.append((i, why))
    if not found:
        return
    i, why = found[0]
    name = f"event_id {table['event_id'].iloc[i].item()!r}" if "event_id" in table else f"row {i}"
    warnings.warn(
        f"{who}: {len(found)} event(s) whose standard QuakeML fields disagree with their lq: "
        f"values, as when another tool edited the file after labquake wrote it; the first, "
        f"{name}: {'; '.join(why)}.  The table holds the lq: values, labquake's as written "
        "(a file without labquake's lq:columns element is read from its standard fields)",
        UserWarning,
        stacklevel=stacklevel,
    )


def _row_id(prep: _Prepared, kind: str, row: int, key: str) -> str:
    """Resource identifier of object ``kind`` of row ``row``: its column's, else labquake's."""
    values = prep.strings.get(ID_COLUMNS[kind])
    value = None if values is None else values[row]
    return f"{prep.prefix}/{kind}/{key}" if value is None else value


def _row_float(prep: _Prepared, name: str, row: int) -> float | None:
    """A finite value of float column ``name`` at ``row``; None when absent or NaN."""
    if name not in prep.data:
        return None
    value = float(prep.data[name][row])
    return value if np.isfinite(value) else None


def _metadata(text_of, who: str):
    """Column list, attrs, run attrs, time origin [ns] and its text from the catalogue's lq:
    texts.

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
    time_origin = DEFAULT_TIME_ORIGIN if time_origin is None else time_origin.strip()
    return columns, attrs, run, _iso_to_ns(time_origin, "time_origin"), time_origin


def _assemble(meta, values_of) -> pd.DataFrame:
    """The table from :func:`_metadata` and ``values_of(column) -> [text or None]``."""
    columns, attrs, run, _, time_origin = meta
    out = {c["name"]: _decode(values_of(c), c["kind"], c["dtype"]) for c in columns}
    df = pd.DataFrame(out, columns=[c["name"] for c in columns])
    df.attrs = attrs
    for key, value in run.items():
        df.attrs.setdefault(key, value)
    # the origins were written from lq:time_origin: it is the table's time origin, whatever
    # an older one the catalogue's own attributes carry (an export given --time-origin)
    df.attrs["time_origin"] = time_origin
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
