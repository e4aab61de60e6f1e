"""Catalogue ⇄ ObsPy ``Catalog`` ⇄ QuakeML 1.2, lossless for every column.

One :class:`obspy.core.event.Event` per row:

- ``Origin``: time = ``time_origin`` + ``t_hypo`` to the nanosecond (``UTCDateTime``
  with ``precision=9``); ``latitude = longitude = 0`` (placeholders, QuakeML requires
  them) with ``referenceSystemID = smi:labquake/reference-system/fault-line`` saying that
  the position is the lab along-fault coordinate ``x_hypo`` [m] kept in the event's
  extra attributes; ``originType = hypocenter``, ``evaluationMode = automatic``.
- ``Magnitude``: ``magnitude`` as ``Mw``; ``FocalMechanism/MomentTensor``:
  ``scalarMoment = moment`` [N m] and ``sourceTimeFunction.duration = duration`` [s].
- Every column of the table, these included, as a custom element in the namespace
  :data:`NAMESPACE` (prefix ``lq``) of the event, its text the exact value (shortest
  round-trip ``repr`` for floats) and attributes ``dtype`` and ``units``::

      <lq:x_hypo dtype="float64" units="m">0.0031415</lq:x_hypo>

  ObsPy users find them in ``event.extra["x_hypo"]["value"]``.  The catalogue carries the
  column list (order, dtypes, units) and the table's ``attrs`` as JSON in
  ``catalog.extra``.

:func:`from_obspy` decodes these back to the original dtypes, so
``from_obspy(to_obspy(events))`` equals ``events``; ``t_hypo`` is taken from its exact
extra value (ObsPy's QuakeML reader rounds origin times to the microsecond; this module's
:func:`read_quakeml` keeps the nanoseconds).  Catalogues without labquake extras (from
other tools) give a minimal table (``t_hypo`` from the origin time, ``magnitude``,
``moment``).

:func:`write_quakeml` formats that document directly (byte for byte what ObsPy's
serializer makes of :func:`to_obspy`'s catalogue, tested) and validates it against
ObsPy's QuakeML 1.2 schemas; :func:`read_quakeml` reads files in labquake's layout
straight from the XML and hands any other QuakeML to ObsPy.  They are 20-30x faster than
the ObsPy object model at 1e4 events (``docs/families.md``).

:func:`read_quakeml` parses with a locked-down parser and refuses any document type
declaration, so external entities (XXE) and entity expansion ("billion laughs") never
reach a parser that would resolve them, nor ObsPy.
"""

from __future__ import annotations

import json
import os
import re
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

__all__ = [
    "NAMESPACE",
    "REFERENCE_SYSTEM_ID",
    "from_obspy",
    "read_quakeml",
    "read_quakeml_catalog",
    "to_obspy",
    "write_quakeml",
]

NAMESPACE = "urn:labquake:catalog:1"
"""XML namespace of the labquake custom elements (prefix ``lq``)."""

REFERENCE_SYSTEM_ID = "smi:labquake/reference-system/fault-line"
"""Origin reference system: lab Cartesian coordinate along the fault, metres."""

DEFAULT_TIME_ORIGIN = "1970-01-01T00:00:00Z"
_QUAKEML_ROOT = "{http://quakeml.org/xmlns/quakeml/1.2}quakeml"
_COORDINATES_NOTE = (
    "labquake laboratory catalogue. Positions are lab Cartesian coordinates along the "
    "fault in metres (lq:x_hypo, lq:x_min, lq:x_max, reference system "
    f"{REFERENCE_SYSTEM_ID}); origin latitude/longitude are placeholders (0). Origin time "
    "is lq time_origin + t_hypo. Every catalogue column is an lq: element of the event "
    f"(namespace {NAMESPACE}) with its dtype and units."
)
_ISO = re.compile(r"^(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d)(?:\.(\d+))?(Z|[+-]\d\d:?\d\d)?$")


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


def _jsonable(value):
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [_jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(value)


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


def to_obspy(events: pd.DataFrame, attrs=None):
    """Convert a catalogue table to an ObsPy ``Catalog`` (one Event per row).

    Parameters
    ----------
    events : pandas.DataFrame
        Catalogue with at least ``t_hypo`` [s]; every column (float, integer, bool or
        string) is kept.
    attrs : mapping, optional
        Run-file attributes (``time_origin``: ISO-8601 UTC instant of time 0, default
        ``events.attrs["time_origin"]`` or 1970-01-01T00:00:00Z; ``scene``, ``source`` …).

    Returns
    -------
    obspy.core.event.Catalog
    """
    from obspy import UTCDateTime
    from obspy.core.event import (
        Catalog,
        Comment,
        CreationInfo,
        Event,
        EventDescription,
        FocalMechanism,
        Magnitude,
        MomentTensor,
        Origin,
        ResourceIdentifier,
        SourceTimeFunction,
    )

    import labquake

    prep = _prepare(events, attrs, "to_obspy")
    t0_ns, columns, prefix = prep.t0_ns, prep.columns, prep.prefix
    t_hypo, ids, data = prep.t_hypo, prep.ids, prep.data
    creation = CreationInfo(agency_id="labquake", author=f"labquake {labquake.__version__}")

    def rid(kind, key):
        return ResourceIdentifier(f"{prefix}/{kind}/{key}")

    cat_events = []
    for row in range(len(events)):
        key = str(ids[row])
        origin = Origin(
            resource_id=rid("origin", key),
            time=UTCDateTime(ns=t0_ns + _seconds_to_ns(t_hypo[row]), precision=9),
            latitude=0.0,
            longitude=0.0,
            reference_system_id=ResourceIdentifier(REFERENCE_SYSTEM_ID),
            origin_type="hypocenter",
            evaluation_mode="automatic",
            method_id=ResourceIdentifier("smi:labquake/method/detect_events"),
        )
        event = Event(
            resource_id=rid("event", key),
            event_type="other event",
            event_descriptions=[
                EventDescription(text=f"labquake laboratory event {key}", type="earthquake name")
            ],
            origins=[origin],
            preferred_origin_id=origin.resource_id,
            creation_info=creation,
        )
        mag = data["magnitude"][row] if "magnitude" in data else np.nan
        if np.isfinite(float(mag)):
            magnitude = Magnitude(
                resource_id=rid("magnitude", key),
                mag=float(mag),
                magnitude_type="Mw",
                origin_id=origin.resource_id,
                evaluation_mode="automatic",
            )
            event.magnitudes = [magnitude]
            event.preferred_magnitude_id = magnitude.resource_id
        m0 = float(data["moment"][row]) if "moment" in data else np.nan
        if np.isfinite(m0):
            dur = float(data["duration"][row]) if "duration" in data else np.nan
            stf = (
                SourceTimeFunction(type="unknown", duration=dur)
                if np.isfinite(dur) and dur >= 0
                else None
            )
            mt = MomentTensor(
                resource_id=rid("momenttensor", key),
                derived_origin_id=origin.resource_id,
                scalar_moment=m0,
                source_time_function=stf,
            )
            fm = FocalMechanism(resource_id=rid("focalmechanism", key), moment_tensor=mt)
            event.focal_mechanisms = [fm]
            event.preferred_focal_mechanism_id = fm.resource_id
        extra = {}
        for c in columns:
            text = _encode(data[c["name"]][row], c["kind"])
            attrib = {"dtype": c["dtype"]}
            if c["units"] is not None:
                attrib["units"] = str(c["units"])
            if text is None:
                attrib["null"] = "true"
            extra[c["name"]] = {"value": text, "namespace": NAMESPACE, "attrib": attrib}
        event.extra = extra
        cat_events.append(event)

    catalog = Catalog(
        events=cat_events,
        resource_id=ResourceIdentifier(f"{prefix}/catalog"),
        description="labquake laboratory-earthquake catalogue",
        comments=[
            Comment(
                text=_COORDINATES_NOTE,
                resource_id=ResourceIdentifier(f"{prefix}/comment/coordinates"),
            )
        ],
        creation_info=creation,
    )
    catalog.extra = {
        name: {"value": text, "namespace": NAMESPACE} for name, text in prep.catalog_extra
    }
    return catalog


def _lq(extra, name):
    item = (extra or {}).get(name)
    if item is None or item.get("namespace") != NAMESPACE:
        return None
    return item


def _origin_ns(event) -> int | None:
    origin = event.preferred_origin() or (event.origins[0] if event.origins else None)
    if origin is None or origin.time is None:
        return None
    return origin.time._ns


def from_obspy(catalog) -> pd.DataFrame:
    """Convert an ObsPy ``Catalog`` (from :func:`to_obspy` or a QuakeML file) to a table.

    Catalogues written by labquake come back with every column, dtype, unit and
    ``attrs``; others give ``event_id``, ``t_hypo`` [s from the earliest origin, recorded
    as ``attrs["time_origin"]``], ``magnitude`` and ``moment``.

    Parameters
    ----------
    catalog : obspy.core.event.Catalog

    Returns
    -------
    pandas.DataFrame
    """
    from obspy.core.event import Catalog

    if not isinstance(catalog, Catalog):
        raise TypeError(f"from_obspy: expected an obspy Catalog; got {type(catalog).__name__}")
    cat_extra = getattr(catalog, "extra", None) or {}
    if _lq(cat_extra, "columns") is None:
        return _from_foreign(catalog)
    meta = _metadata(lambda name: (_lq(cat_extra, name) or {}).get("value"), "from_obspy")
    t0_ns = meta[3]

    def values_of(c):
        name, kind = c["name"], c["kind"]
        values = []
        for k, event in enumerate(catalog):
            item = _lq(getattr(event, "extra", None), name)
            if item is None:
                values.append(_fallback_value(event, name, kind, t0_ns, k))
                continue
            attrib = item.get("attrib") or {}
            if attrib.get("null") == "true":
                values.append(None)
            else:
                text = item.get("value")
                values.append("" if text is None and kind == "s" else text)
        return values

    return _assemble(meta, values_of)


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


def _fallback_value(event, name, kind, t0_ns, k):
    """A column an event lacks (e.g. an event added by another tool): derive or refuse."""
    if name == "t_hypo":
        ns = _origin_ns(event)
        if ns is not None:
            return repr((ns - t0_ns) / 1e9)
    if name == "magnitude":
        mag = event.preferred_magnitude() or (event.magnitudes[0] if event.magnitudes else None)
        if mag is not None and mag.mag is not None:
            return repr(float(mag.mag))
    if name == "moment":
        fm = event.preferred_focal_mechanism()
        if fm is not None and fm.moment_tensor and fm.moment_tensor.scalar_moment is not None:
            return repr(float(fm.moment_tensor.scalar_moment))
    if kind == "f":
        return None
    raise ValueError(
        f"from_obspy: event {k} ({event.resource_id}) has no lq:{name} value and it cannot "
        "be derived from standard QuakeML fields"
    )


def _from_foreign(catalog) -> pd.DataFrame:
    from obspy import UTCDateTime

    ns = [_origin_ns(e) for e in catalog]
    if any(v is None for v in ns):
        k = ns.index(None)
        raise ValueError(f"from_obspy: event {k} has no origin time")
    t0 = min(ns) if ns else 0
    mags, moments = [], []
    for e in catalog:
        mag = e.preferred_magnitude() or (e.magnitudes[0] if e.magnitudes else None)
        mags.append(np.nan if mag is None or mag.mag is None else float(mag.mag))
        fm = e.preferred_focal_mechanism() or (
            e.focal_mechanisms[0] if e.focal_mechanisms else None
        )
        mt = fm.moment_tensor if fm is not None else None
        moments.append(
            np.nan if mt is None or mt.scalar_moment is None else float(mt.scalar_moment)
        )
    df = pd.DataFrame(
        {
            "event_id": np.arange(len(ns), dtype=np.int64),
            "t_hypo": np.array([(v - t0) / 1e9 for v in ns], dtype=np.float64),
            "magnitude": np.array(mags, dtype=np.float64),
            "moment": np.array(moments, dtype=np.float64),
        }
    )
    df.attrs = {
        "time_origin": str(UTCDateTime(ns=t0, precision=9)),
        "units": {"event_id": "1", "t_hypo": "s", "magnitude": "1", "moment": "N m"},
        "source": "QuakeML (no labquake extras)",
    }
    return df


# ----------------------------------------------------------------- direct QuakeML writer
#
# The writer emits, byte for byte, the document that ObsPy's QuakeML serializer makes of
# ``to_obspy(events, attrs)`` with ``nsmap={"lq": NAMESPACE}`` (tested), without building
# one Python object per event and field: the layout is fixed, so it is a template, and
# only the values are formatted.  Text is escaped as libxml2 escapes it.

_BED_NS = "http://quakeml.org/xmlns/bed/1.2"
_Q_NS = "http://quakeml.org/xmlns/quakeml/1.2"
_HEAD = (
    "<?xml version='1.0' encoding='utf-8'?>\n"
    f'<q:quakeml xmlns:lq="{NAMESPACE}" xmlns="{_BED_NS}" xmlns:q="{_Q_NS}">\n'
)
_TAIL = "  </eventParameters>\n</q:quakeml>\n"
_EVENT_TYPE = "other event"
_CHUNK_EVENTS = 2000  # events formatted, validated and written at a time (bounded memory)
# characters XML 1.0 cannot carry (lxml refuses them too)
_NOT_XML = re.compile("[^\t\n\r\x20-\ud7ff\ue000-\ufffd\U00010000-\U0010ffff]")
# ObsPy's test of a QuakeML resource identifier, and the part a key may hold
_QUAKEML_ID = re.compile(
    r"(smi|quakeml):[\w\d][\w\d\-\.\*\(\)_~']{2,}/[\w\d\-\.\*\(\)_~'][\w\d\-\.\*\(\)\+\?_~'=,;#/&]*"
)
_ID_KEY = re.compile(r"[\w\d\-\.\*\(\)\+\?_~'=,;#/&]*")


def _xml_checked(value: str, where: str) -> str:
    bad = _NOT_XML.search(value)
    if bad is not None:
        raise ValueError(
            f"write_quakeml: {where} holds the character {bad.group()!r}, which XML 1.0 "
            "cannot carry"
        )
    return value


def _xml_text(value: str, where: str) -> str:
    """Element text escaped as libxml2 does (``&``, ``<``, ``>``, carriage return)."""
    value = _xml_checked(value, where)
    if "&" in value:
        value = value.replace("&", "&amp;")
    if "<" in value:
        value = value.replace("<", "&lt;")
    if ">" in value:
        value = value.replace(">", "&gt;")
    if "\r" in value:
        value = value.replace("\r", "&#13;")
    return value


def _xml_attr(value: str, where: str) -> str:
    """Attribute value escaped as libxml2 does (also ``"``, tab and line ends)."""
    value = _xml_text(value, where).replace('"', "&quot;")
    return value.replace("\n", "&#10;").replace("\t", "&#9;")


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


def _iso_times(ns: list) -> list:
    """``str(UTCDateTime(ns=v, precision=9))`` for every ``v``."""
    lo, hi = -(2**63) + 1, 2**63 - 1
    if ns and lo <= min(ns) and max(ns) <= hi:
        text = np.datetime_as_string(np.array(ns, dtype="datetime64[ns]"), unit="ns")
        return [s + "Z" for s in text.tolist()]
    from obspy import UTCDateTime

    return [str(UTCDateTime(ns=v, precision=9)) for v in ns]


def _column_texts(values: np.ndarray, kind: str, name: str, first_row: int) -> list:
    """Escaped text of every value of a column (None for a null), as :func:`_encode`."""
    if kind == "f" and values.dtype.kind == "f":
        return list(map(repr, values.astype(np.float64).tolist()))
    if kind in "iu" and values.dtype.kind in "iu":
        return list(map(str, values.tolist()))
    if kind == "b" and values.dtype.kind == "b":
        return ["true" if v else "false" for v in values.tolist()]
    texts = [_encode(v, kind) for v in values]
    if kind == "s":
        texts = [
            None if v is None else _xml_text(v, f"column {name!r} at row {first_row + k}")
            for k, v in enumerate(texts)
        ]
    return texts


def _floats(data: dict, name: str, a: int, b: int) -> list:
    return [float(v) for v in data[name][a:b]] if name in data else [float("nan")] * (b - a)


class _Writer:
    """Formats the document of :func:`to_obspy` + ObsPy's serializer, a chunk at a time."""

    def __init__(self, events: pd.DataFrame, attrs):
        from lxml import etree

        import labquake

        prep = _prepare(events, attrs, "write_quakeml")
        self.prep, self.n = prep, len(events)
        p = prep.prefix
        if _QUAKEML_ID.fullmatch(f"{p}/event/0") is None:
            raise ValueError(f"write_quakeml: {p!r} is not a valid QuakeML identifier prefix")
        author = _xml_text(f"labquake {labquake.__version__}", "the labquake version")
        self.creation = {
            i: f"<creationInfo>\n{i}  <agencyID>labquake</agencyID>\n"
            f"{i}  <author>{author}</author>\n{i}</creationInfo>\n"
            for i in ("    ", "      ")
        }
        self.head = (
            _HEAD
            + f'  <eventParameters publicID="{p}/catalog">\n'
            + "    <description>labquake laboratory-earthquake catalogue</description>\n"
            + f'    <comment id="{p}/comment/coordinates">\n'
            + f"      <text>{_xml_text(_COORDINATES_NOTE, 'the catalogue comment')}</text>\n"
            + "    </comment>\n"
            + "    "
            + self.creation["    "]
        )
        self.tail = (
            "".join(
                f"    <lq:{name}>{_xml_text(text, f'lq:{name}')}</lq:{name}>\n"
                for name, text in prep.catalog_extra
            )
            + _TAIL
        )
        self.elements = []  # per column: (start tag without ">", end tag, empty null element)
        for c in prep.columns:
            name = c["name"]
            try:
                etree.QName(NAMESPACE, name)
            except ValueError:
                raise ValueError(
                    f"write_quakeml: column name {name!r} is not a valid XML element name"
                ) from None
            start = f'      <lq:{name} dtype="{_xml_attr(c["dtype"], f"the dtype of {name!r}")}"'
            if c["units"] is not None:
                start += f' units="{_xml_attr(str(c["units"]), f"the units of {name!r}")}"'
            self.elements.append((start + ">", f"</lq:{name}>\n", start + ' null="true"/>\n'))
        self.keys = [str(v) for v in prep.ids]
        for row, key in enumerate(self.keys):
            if _ID_KEY.fullmatch(key) is None:
                raise ValueError(
                    f"write_quakeml: event_id {key!r} at row {row} cannot be part of a QuakeML "
                    "resource identifier (letters, digits and -.*()+?_~'=,;#/& only)"
                )

    def events(self, a: int, b: int) -> tuple[list, list]:
        """The ``<event>`` elements of rows ``a:b`` and the layout of each."""
        prep, p = self.prep, self.prep.prefix
        times = _iso_times(_ns_of(prep.t0_ns, prep.t_hypo[a:b]))
        mags = _floats(prep.data, "magnitude", a, b)
        moments = _floats(prep.data, "moment", a, b)
        durations = prep.data.get("duration")
        lq = []
        for c, (start, end, null) in zip(prep.columns, self.elements, strict=True):
            texts = _column_texts(prep.data[c["name"]][a:b], c["kind"], c["name"], a)
            lq.append([null if t is None else start + t + end for t in texts])
        blocks = ["".join(parts) for parts in zip(*lq, strict=True)] if lq else [""] * (b - a)
        creation = self.creation["      "]
        out, layouts = [], []
        for k in range(b - a):
            key = self.keys[a + k].replace("&", "&amp;")
            has_mag = np.isfinite(mags[k])
            has_fm = np.isfinite(moments[k])
            # as to_obspy: the duration is read only where there is a moment
            dur = float(durations[a + k]) if has_fm and durations is not None else float("nan")
            has_stf = bool(np.isfinite(dur) and dur >= 0)
            parts = [
                f'    <event publicID="{p}/event/{key}">\n'
                f"      <preferredOriginID>{p}/origin/{key}</preferredOriginID>\n"
            ]
            if has_mag:
                parts.append(
                    f"      <preferredMagnitudeID>{p}/magnitude/{key}</preferredMagnitudeID>\n"
                )
            if has_fm:
                parts.append(
                    f"      <preferredFocalMechanismID>{p}/focalmechanism/{key}"
                    "</preferredFocalMechanismID>\n"
                )
            parts.append(
                f"      <type>{_EVENT_TYPE}</type>\n"
                "      <description>\n"
                f"        <text>labquake laboratory event {key}</text>\n"
                "        <type>earthquake name</type>\n"
                "      </description>\n"
                f"      {creation}"
                f'      <origin publicID="{p}/origin/{key}">\n'
                f"        <time>\n          <value>{times[k]}</value>\n        </time>\n"
                "        <latitude>\n          <value>0.0</value>\n        </latitude>\n"
                "        <longitude>\n          <value>0.0</value>\n        </longitude>\n"
                f"        <referenceSystemID>{REFERENCE_SYSTEM_ID}</referenceSystemID>\n"
                "        <methodID>smi:labquake/method/detect_events</methodID>\n"
                "        <type>hypocenter</type>\n"
                "        <evaluationMode>automatic</evaluationMode>\n"
                "      </origin>\n"
            )
            if has_mag:
                parts.append(
                    f'      <magnitude publicID="{p}/magnitude/{key}">\n'
                    f"        <mag>\n          <value>{mags[k]!r}</value>\n        </mag>\n"
                    "        <type>Mw</type>\n"
                    f"        <originID>{p}/origin/{key}</originID>\n"
                    "        <evaluationMode>automatic</evaluationMode>\n"
                    "      </magnitude>\n"
                )
            if has_fm:
                stf = (
                    "          <sourceTimeFunction>\n"
                    "            <type>unknown</type>\n"
                    f"            <duration>{dur!r}</duration>\n"
                    "          </sourceTimeFunction>\n"
                    if has_stf
                    else ""
                )
                parts.append(
                    f'      <focalMechanism publicID="{p}/focalmechanism/{key}">\n'
                    f'        <momentTensor publicID="{p}/momenttensor/{key}">\n'
                    f"          <derivedOriginID>{p}/origin/{key}</derivedOriginID>\n"
                    "          <scalarMoment>\n"
                    f"            <value>{moments[k]!r}</value>\n"
                    f"          </scalarMoment>\n{stf}"
                    "        </momentTensor>\n"
                    "      </focalMechanism>\n"
                )
            parts.append(blocks[k])
            parts.append("    </event>\n")
            out.append("".join(parts))
            layouts.append((bool(has_mag), bool(has_fm), has_stf))
        return out, layouts


def _schema(kind: str):
    """ObsPy's QuakeML 1.2 schema (``kind`` "rng": RelaxNG, what ObsPy's validate=True
    checks; "xsd": the W3C XML Schema shipped beside it), parsed once."""
    return _schemas()[kind]


_SCHEMAS: dict = {}


def _schemas() -> dict:
    if not _SCHEMAS:
        import obspy.io.quakeml.core
        from lxml import etree

        data = Path(obspy.io.quakeml.core.__file__).parent / "data"
        _SCHEMAS["rng"] = etree.RelaxNG(etree.parse(str(data / "QuakeML-1.2.rng")))
        _SCHEMAS["xsd"] = etree.XMLSchema(etree.parse(str(data / "QuakeML-1.2.xsd")))
    return _SCHEMAS


def _check(writer: _Writer, events: list, first_row: int, kind: str) -> None:
    """Validate the head, ``events`` and the tail as one document; name the first bad row."""
    from lxml import etree

    schema = _schema(kind)
    doc = etree.fromstring((writer.head + "".join(events) + writer.tail).encode("utf-8"))
    if schema.validate(doc):
        return
    where = "the catalogue head or tail"
    error = schema.error_log.last_error
    for k, event in enumerate(events):  # find the first event that fails on its own
        one = etree.fromstring((writer.head + event + writer.tail).encode("utf-8"))
        if not schema.validate(one):
            row = first_row + k if first_row >= 0 else -1
            where = f"the event of row {row} (event_id {writer.keys[row]})" if row >= 0 else ""
            error = schema.error_log.last_error
            break
    name = "RelaxNG" if kind == "rng" else "XML Schema"
    raise ValueError(f"write_quakeml: {where} fails the QuakeML 1.2 {name}: {error}")


def write_quakeml(events: pd.DataFrame, path, attrs=None, validate=True) -> Path:
    """Write a catalogue as QuakeML 1.2, validated against ObsPy's QuakeML schema.

    The file is the document ObsPy would write for ``to_obspy(events, attrs)`` (byte for
    byte), formatted directly and a chunk of events at a time, so memory stays bounded
    and 1e5 events take seconds instead of minutes.

    Parameters
    ----------
    events : pandas.DataFrame
    path : str or os.PathLike
        Destination; written as ``path.partial`` and renamed when complete.
    attrs : mapping, optional
        Run-file attributes (see :func:`to_obspy`).
    validate : {True, False, "relaxng"}, default True
        Check before the file is renamed into place.  True: every event against the
        QuakeML 1.2 XML Schema that ObsPy ships, and the catalogue with one event of each
        layout (with or without magnitude, moment, source time function) against ObsPy's
        RelaxNG schema, the one ``Catalog.write(validate=True)`` uses.  The two schemas
        give the same types and patterns to every value the writer varies (times,
        numbers, resource identifiers).  "relaxng": every event against the RelaxNG
        schema (ObsPy's full check, about 0.3 ms per event).  False: no check.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        Bad table (as :func:`to_obspy`), an ``event_id`` that cannot be part of a
        resource identifier, a string XML cannot carry, or a failed validation (naming
        the row); no file is left behind.
    """
    if validate not in (True, False, "relaxng"):
        raise ValueError(f"write_quakeml: validate={validate!r}; expected True, False or 'relaxng'")
    path = Path(path)
    writer = _Writer(events, attrs)
    partial = path.with_name(path.name + ".partial")
    samples: dict = {}  # layout -> first event with it
    try:
        with open(partial, "wb") as fh:
            fh.write(writer.head.encode("utf-8"))
            for a in range(0, writer.n, _CHUNK_EVENTS):
                b = min(a + _CHUNK_EVENTS, writer.n)
                chunk, layouts = writer.events(a, b)
                if validate:
                    _check(writer, chunk, a, "rng" if validate == "relaxng" else "xsd")
                    for k, layout in enumerate(layouts):
                        samples.setdefault(layout, (a + k, chunk[k]))
                fh.write("".join(chunk).encode("utf-8"))
            fh.write(writer.tail.encode("utf-8"))
        if validate is True:
            rows = sorted(samples.values())
            for row, event in rows:
                _check(writer, [event], row, "rng")
            if not rows:
                _check(writer, [], -1, "rng")
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    os.replace(partial, path)
    return path


_DOCTYPE_REFUSED = (
    "has a document type declaration (<!DOCTYPE ...>); QuakeML needs none and it is "
    "refused for safety (external entities, entity expansion)"
)


def _declares_doctype(path: Path, chunk: int = 1 << 16) -> bool:
    """Whether the prolog (before the root element) holds ``<!DOCTYPE``.

    Checked on the raw bytes before any XML parser runs, so a hostile internal subset is
    never parsed.  UTF-16/32 files are recognised by their byte-order mark.
    """
    with open(path, "rb") as fh:
        head = b""
        while True:
            data = fh.read(chunk)
            head += data
            if head.startswith((b"\xff\xfe\x00\x00", b"\x00\x00\xfe\xff")):
                text = head.decode("utf-32", errors="ignore")
            elif head.startswith((b"\xff\xfe", b"\xfe\xff")):
                text = head.decode("utf-16", errors="ignore")
            else:
                text = head.decode("latin-1")
            text = re.sub(r"<!--.*?-->", "", text, flags=re.S)
            root = re.search(r"<(?![?!])", text)
            prolog = text if root is None else text[: root.start()]
            if "<!DOCTYPE" in prolog.upper():
                return True
            if root is not None or not data or len(head) > (64 << 20):
                return False


_PARSER_OPTIONS = {
    "resolve_entities": False,
    "load_dtd": False,
    "dtd_validation": False,
    "no_network": True,
    "huge_tree": False,
}
_NULL = object()  # an lq: element with null="true"


def _refuse_doctype_or_foreign_root(tree, path: Path) -> None:
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise ValueError(f"read_quakeml: {str(path)!r} {_DOCTYPE_REFUSED}")
    root = tree.getroot()
    if root.tag != _QUAKEML_ROOT:
        raise ValueError(
            f"read_quakeml: {str(path)!r} has root element {root.tag!r}; expected "
            f"{_QUAKEML_ROOT!r} (a QuakeML 1.2 document)"
        )


def _safe_tree(path: Path):
    """Refuse DOCTYPE; parse with entities, DTDs and network off; return the tree."""
    from lxml import etree

    if _declares_doctype(path):
        raise ValueError(f"read_quakeml: {str(path)!r} {_DOCTYPE_REFUSED}")
    try:
        tree = etree.parse(str(path), etree.XMLParser(**_PARSER_OPTIONS))
    except etree.XMLSyntaxError as exc:
        raise ValueError(f"read_quakeml: {str(path)!r} is not well-formed XML: {exc}") from None
    _refuse_doctype_or_foreign_root(tree, path)
    return tree


def _read_direct(path: Path) -> pd.DataFrame | None:
    """The table of a file in labquake's layout, read straight from the XML; else None.

    Labquake's layout: one ``eventParameters`` under the root carrying ``lq:columns``,
    and under it events whose ``lq:`` children are exactly the listed columns, in one
    order, each holding text only.  Such a file gives what :func:`from_obspy` of ObsPy's
    reading gives (every value comes from the ``lq:`` elements), without building ObsPy
    objects.  The file is parsed incrementally (events are dropped once read) with the
    locked-down parser of :func:`_safe_tree`, after the same DOCTYPE refusal.
    """
    from lxml import etree

    if _declares_doctype(path):
        raise ValueError(f"read_quakeml: {str(path)!r} {_DOCTYPE_REFUSED}")
    event_tag, params_tag = f"{{{_BED_NS}}}event", f"{{{_BED_NS}}}eventParameters"
    lq = f"{{{NAMESPACE}}}"
    tags, cells = None, None  # lq: tags of the first event; per tag, the value of each event
    context = etree.iterparse(str(path), events=("end",), tag=event_tag, **_PARSER_OPTIONS)
    try:
        for _, event in context:
            parent = event.getparent()
            if tags is None:
                _refuse_doctype_or_foreign_root(event.getroottree(), path)
            if parent is None or parent.tag != params_tag or parent.getparent() is None:
                return None
            row_tags, row = [], []
            for child in event.iterchildren(f"{lq}*"):
                if len(child):
                    return None
                row_tags.append(child.tag)
                row.append(_NULL if child.get("null") == "true" else child.text)
            if tags is None:
                tags = row_tags
                if len(set(tags)) != len(tags):
                    return None
                cells = [[] for _ in tags]
            elif row_tags != tags:
                return None
            for column, value in zip(cells, row, strict=True):
                column.append(value)
            event.clear(keep_tail=True)
            while event.getprevious() is not None:
                del parent[0]
        root = context.root
    except etree.XMLSyntaxError as exc:
        raise ValueError(f"read_quakeml: {str(path)!r} is not well-formed XML: {exc}") from None
    _refuse_doctype_or_foreign_root(root.getroottree(), path)
    params = [el for el in root if el.tag == params_tag]
    if len(params) != 1 or params[0].getparent() is not root:
        return None
    texts = {}
    for child in params[0].iterchildren(f"{lq}*"):
        if len(child) or child.tag in texts:
            return None
        texts[child.tag] = child.text
    if f"{lq}columns" not in texts:
        return None
    meta = _metadata(lambda name: texts.get(lq + name), "read_quakeml")
    names = [lq + str(c["name"]) for c in meta[0]]
    position = {tag: k for k, tag in enumerate(tags or names)}
    if tags is not None and set(names) != set(tags):
        return None

    def values_of(c):
        if cells is None:
            return []
        empty = "" if c["kind"] == "s" else None  # as from_obspy reads an empty element
        return [
            None if v is _NULL else empty if v is None else v
            for v in cells[position[lq + str(c["name"])]]
        ]

    return _assemble(meta, values_of)


def read_quakeml_catalog(path):
    """Read a QuakeML file safely into an ObsPy ``Catalog`` with nanosecond origin times.

    The file is first parsed with a parser that resolves no entities, loads no DTD and
    uses no network, and refused if it declares a document type; only then is it handed
    to ObsPy.  Origin times keep every fractional digit of the file (ObsPy alone rounds to
    the microsecond).

    Raises
    ------
    FileNotFoundError, ValueError
        Missing file; malformed XML, DOCTYPE/entities, not QuakeML, or ObsPy cannot read it.
    """
    from lxml import etree
    from obspy import UTCDateTime
    from obspy.io.quakeml.core import Unpickler

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"read_quakeml: file {str(path)!r} does not exist")
    tree = _safe_tree(path)
    times = {}
    bed = "{http://quakeml.org/xmlns/bed/1.2}"
    for origin in tree.iter(f"{bed}origin"):
        value = origin.find(f"{bed}time/{bed}value")
        if value is not None and value.text:
            times[origin.get("publicID")] = value.text.strip()
    try:
        catalog = Unpickler().loads(etree.tostring(tree))
    except Exception as exc:  # ObsPy raises many kinds on bad content
        raise ValueError(f"read_quakeml: ObsPy could not read {str(path)!r}: {exc}") from None
    for event in catalog:
        for origin in event.origins:
            text = times.get(str(origin.resource_id))
            if text is not None:
                origin.time = UTCDateTime(ns=_iso_to_ns(text, "origin time"), precision=9)
    return catalog


def read_quakeml(path) -> pd.DataFrame:
    """Read a QuakeML file back into a catalogue table.

    Files in labquake's layout (from :func:`write_quakeml`) are read straight from the
    XML; any other QuakeML goes through ObsPy, ``from_obspy(read_quakeml_catalog(path))``.
    Both give the table of ``from_obspy(obspy.read_events(path))``, and both refuse
    document type declarations before parsing and parse with entities, DTDs and network
    off (see :func:`read_quakeml_catalog`).

    Raises
    ------
    FileNotFoundError, ValueError
        Missing file; malformed XML, DOCTYPE/entities, not QuakeML, corrupt ``lq:``
        metadata, or ObsPy cannot read it.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"read_quakeml: file {str(path)!r} does not exist")
    table = _read_direct(path)
    return from_obspy(read_quakeml_catalog(path)) if table is None else table
