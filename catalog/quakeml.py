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

:func:`read_quakeml` parses with a locked-down parser first and refuses any document type
declaration, so external entities (XXE) and entity expansion ("billion laughs") never
reach ObsPy.
"""

from __future__ import annotations

import json
import os
import re
from fractions import Fraction
from pathlib import Path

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


def _kind(series: pd.Series, name: str) -> str:
    kind = series.dtype.kind
    if kind in "fiub":
        return kind
    if kind in "OSU" or isinstance(series.dtype, pd.StringDtype):
        return "s"
    raise ValueError(
        f"to_obspy: column {name!r} has dtype {series.dtype}; expected float, integer, bool "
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

    if not isinstance(events, pd.DataFrame):
        raise TypeError(f"to_obspy: events must be a pandas.DataFrame; got {type(events).__name__}")
    if attrs is not None and not hasattr(attrs, "get"):
        raise TypeError(f"to_obspy: attrs must be a mapping; got {type(attrs).__name__}")
    if "t_hypo" not in events.columns:
        raise ValueError("to_obspy: the catalogue has no column 't_hypo' (origin time)")
    t_hypo = events["t_hypo"].to_numpy(dtype=np.float64)
    if not np.all(np.isfinite(t_hypo)):
        row = int(np.flatnonzero(~np.isfinite(t_hypo))[0])
        raise ValueError(
            f"to_obspy: 't_hypo' is {float(t_hypo[row])!r} at row {row}; expected finite"
        )
    if len(set(map(str, events.columns))) != events.shape[1]:
        raise ValueError("to_obspy: column names must be unique strings")
    time_origin = _time_origin(events, attrs)
    t0_ns = _iso_to_ns(time_origin, "time_origin")
    units = dict(events.attrs.get("units", {}) or {})
    columns = []
    for name in events.columns:
        name = str(name)
        if not re.fullmatch(r"[A-Za-z_][\w.\-]*", name):
            raise ValueError(f"to_obspy: column name {name!r} is not a valid XML element name")
        kind = _kind(events[name], name)
        columns.append(
            {"name": name, "kind": kind, "dtype": str(events[name].dtype), "units": units.get(name)}
        )
    tag = _tag(events, attrs)
    prefix = f"smi:labquake/{tag}"
    creation = CreationInfo(agency_id="labquake", author=f"labquake {labquake.__version__}")

    def rid(kind, key):
        return ResourceIdentifier(f"{prefix}/{kind}/{key}")

    ids = events["event_id"].to_numpy() if "event_id" in events.columns else np.arange(len(events))
    data = {c["name"]: events[c["name"]].to_numpy() for c in columns}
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
    run_attrs = _jsonable(dict(attrs)) if attrs is not None else None
    catalog.extra = {
        "time_origin": {"value": time_origin, "namespace": NAMESPACE},
        "columns": {"value": json.dumps(columns), "namespace": NAMESPACE},
        "attrs": {"value": json.dumps(_jsonable(dict(events.attrs))), "namespace": NAMESPACE},
    }
    if run_attrs is not None:
        catalog.extra["run_attrs"] = {"value": json.dumps(run_attrs), "namespace": NAMESPACE}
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
    spec = _lq(cat_extra, "columns")
    if spec is None:
        return _from_foreign(catalog)
    try:
        columns = json.loads(spec["value"])
        attrs = json.loads(_lq(cat_extra, "attrs")["value"]) if _lq(cat_extra, "attrs") else {}
        run = (
            json.loads(_lq(cat_extra, "run_attrs")["value"]) if _lq(cat_extra, "run_attrs") else {}
        )
    except (TypeError, ValueError, KeyError) as exc:
        raise ValueError(
            f"from_obspy: the catalogue's lq:columns/lq:attrs are corrupt ({exc})"
        ) from None
    time_origin = _lq(cat_extra, "time_origin")
    t0_ns = _iso_to_ns(time_origin["value"] if time_origin else DEFAULT_TIME_ORIGIN, "time_origin")
    out = {}
    for c in columns:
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
        out[name] = _decode(values, kind, c["dtype"])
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


def write_quakeml(events: pd.DataFrame, path, attrs=None, validate: bool = True) -> Path:
    """Write a catalogue as QuakeML 1.2 (validated against the schema by ObsPy).

    Parameters
    ----------
    events : pandas.DataFrame
    path : str or os.PathLike
        Destination; written as ``path.partial`` and renamed when complete.
    attrs : mapping, optional
        Run-file attributes (see :func:`to_obspy`).
    validate : bool, default True
        Validate against the QuakeML 1.2 schema before the file is renamed into place.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    catalog = to_obspy(events, attrs)
    partial = path.with_name(path.name + ".partial")
    try:
        catalog.write(str(partial), format="QUAKEML", validate=validate, nsmap={"lq": NAMESPACE})
    except AssertionError as exc:
        partial.unlink(missing_ok=True)
        raise ValueError(f"write_quakeml: ObsPy's QuakeML validation failed: {exc}") from None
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


def _safe_tree(path: Path):
    """Refuse DOCTYPE; parse with entities, DTDs and network off; return the tree."""
    from lxml import etree

    if _declares_doctype(path):
        raise ValueError(f"read_quakeml: {str(path)!r} {_DOCTYPE_REFUSED}")
    parser = etree.XMLParser(
        resolve_entities=False,
        load_dtd=False,
        dtd_validation=False,
        no_network=True,
        huge_tree=False,
    )
    try:
        tree = etree.parse(str(path), parser)
    except etree.XMLSyntaxError as exc:
        raise ValueError(f"read_quakeml: {str(path)!r} is not well-formed XML: {exc}") from None
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise ValueError(f"read_quakeml: {str(path)!r} {_DOCTYPE_REFUSED}")
    root = tree.getroot()
    if root.tag != _QUAKEML_ROOT:
        raise ValueError(
            f"read_quakeml: {str(path)!r} has root element {root.tag!r}; expected "
            f"{_QUAKEML_ROOT!r} (a QuakeML 1.2 document)"
        )
    return tree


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
    """Read a QuakeML file written by :func:`write_quakeml` back into a catalogue table.

    See :func:`read_quakeml_catalog` for the safety checks; the table is
    ``from_obspy(read_quakeml_catalog(path))``.
    """
    return from_obspy(read_quakeml_catalog(path))
