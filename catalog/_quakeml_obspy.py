"""Catalogue table ⇄ ObsPy ``Catalog``, through ObsPy's event object model.

:func:`to_obspy` builds one ``Event`` per row in labquake's layout (described in
:mod:`labquake.catalog.quakeml`); :func:`from_obspy` rebuilds the table from the ``lq:``
extras, derives a column an event lacks from the standard fields, and gives the table of
the standard fields for catalogues from other tools (positions, depth, magnitude and its
type, moment, event type, resource identifiers, exact origin times); events without an
origin time are skipped with a warning, or refused.
"""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd

from labquake.data_schema.catalog import column_units

from ._quakeml_schema import (
    _CATALOG_DESCRIPTION,
    _COORDINATES_NOTE,
    _EVENT_TYPE,
    _GEO_CATALOG_DESCRIPTION,
    _GEO_COORDINATES_NOTE,
    _INT64_NS,
    _METHOD_ID,
    ID_COLUMNS,
    NAMESPACE,
    REFERENCE_SYSTEM_ID,
    _assemble,
    _encode,
    _floats,
    _metadata,
    _prepare,
    _row_float,
    _row_id,
    _seconds_to_ns,
    _stf_duration,
)


def to_obspy(events: pd.DataFrame, attrs=None):
    """Convert a catalogue table to an ObsPy ``Catalog`` (one Event per row).

    Parameters
    ----------
    events : pandas.DataFrame
        Catalogue with at least ``t_hypo`` [s]; every column (float, integer, bool or
        string) is kept.  The columns of the standard QuakeML fields, where present, give
        those fields instead of labquake's values: ``origin_time_ns`` the origin time
        (checked against ``time_origin`` + ``t_hypo``), ``latitude`` and ``longitude``
        (both or neither; geographic origins, without labquake's lab conventions),
        ``depth``, ``magnitude_type`` (else Mw), ``event_type`` (else "other event" for
        a lab catalogue) and the resource identifiers ``resource_id``, ``origin_id``,
        ``magnitude_id``, ``focal_mechanism_id``, ``moment_tensor_id`` (labquake's
        where missing); ``attrs["catalog_resource_id"]`` names the catalogue.
    attrs : mapping, optional
        Run-file attributes (``time_origin``: ISO-8601 UTC instant of time 0, default
        ``events.attrs["time_origin"]`` or 1970-01-01T00:00:00Z; ``scene``, ``source`` …).

    Returns
    -------
    obspy.core.event.Catalog

    Raises
    ------
    TypeError, ValueError
        Not a table; no or non-finite ``t_hypo``; a bad ``time_origin``, dtype or column
        name; only one of ``latitude``/``longitude``; a latitude outside [-90, 90], an
        infinite longitude or depth; an ``event_type`` QuakeML does not know; an
        ``origin_time_ns`` that disagrees with ``time_origin`` + ``t_hypo``.  Each error
        names the column, the row and the value.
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
    t_hypo, ids, data, geo = prep.t_hypo, prep.ids, prep.data, prep.geographic
    mags = _floats(data, "magnitude", 0, len(events))
    moments = _floats(data, "moment", 0, len(events))
    mag_types = prep.strings.get("magnitude_type")
    event_types = prep.strings.get("event_type")
    creation = CreationInfo(agency_id="labquake", author=f"labquake {labquake.__version__}")

    cat_events = []
    for row in range(len(events)):
        key = str(ids[row])

        def rid(kind, row=row, key=key):
            return ResourceIdentifier(_row_id(prep, kind, row, key))

        ns = t0_ns + _seconds_to_ns(t_hypo[row]) if prep.origin_ns is None else prep.origin_ns[row]
        origin = Origin(resource_id=rid("origin"), time=UTCDateTime(ns=ns, precision=9))
        if geo:  # the position as the columns give it, and nothing labquake-specific
            origin.latitude = _row_float(prep, "latitude", row)
            origin.longitude = _row_float(prep, "longitude", row)
        else:
            origin.latitude, origin.longitude = 0.0, 0.0
        origin.depth = _row_float(prep, "depth", row)
        if not geo:
            origin.reference_system_id = ResourceIdentifier(REFERENCE_SYSTEM_ID)
            origin.origin_type = "hypocenter"
            origin.evaluation_mode = "automatic"
            origin.method_id = ResourceIdentifier(_METHOD_ID)
        event = Event(
            resource_id=rid("event"),
            event_type=_EVENT_TYPE if event_types is None and not geo else None,
            origins=[origin],
            preferred_origin_id=origin.resource_id,
        )
        if event_types is not None:
            event.event_type = event_types[row]
        if not geo:
            event.event_descriptions = [
                EventDescription(text=f"labquake laboratory event {key}", type="earthquake name")
            ]
            event.creation_info = creation
        if np.isfinite(mags[row]):
            magnitude = Magnitude(
                resource_id=rid("magnitude"),
                mag=mags[row],
                magnitude_type="Mw" if mag_types is None else mag_types[row],
            )
            if not geo:
                magnitude.origin_id = origin.resource_id
                magnitude.evaluation_mode = "automatic"
            event.magnitudes = [magnitude]
            event.preferred_magnitude_id = magnitude.resource_id
        if np.isfinite(moments[row]):
            dur = _stf_duration(data, row)
            stf = None if dur is None else SourceTimeFunction(type="unknown", duration=dur)
            mt = MomentTensor(
                resource_id=rid("momenttensor"),
                derived_origin_id=origin.resource_id,
                scalar_moment=moments[row],
                source_time_function=stf,
            )
            fm = FocalMechanism(resource_id=rid("focalmechanism"), moment_tensor=mt)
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
        resource_id=ResourceIdentifier(prep.catalog_id),
        description=_GEO_CATALOG_DESCRIPTION if geo else _CATALOG_DESCRIPTION,
        comments=[
            Comment(
                text=_GEO_COORDINATES_NOTE if geo else _COORDINATES_NOTE,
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


def _preferred(items, wanted):
    """The item of ``items`` whose resource identifier is ``wanted``, else the first.

    Looked up among ``items`` only (not in ObsPy's registry of referred objects, which can
    hold an object of another catalogue), and without truth-testing ObsPy objects: their
    ``bool`` compares every attribute with a default, and times of different precision
    with it (ObsPy's "Comparing UTCDateTime objects of different precision" warning).
    """
    if wanted is not None:
        wanted = str(wanted)
        for item in items:
            if str(item.resource_id) == wanted:
                return item
    return items[0] if len(items) else None


def _origin_of(event):
    """The preferred origin, else the first; None for none."""
    return _preferred(event.origins, event.preferred_origin_id)


def _magnitude_of(event):
    """The preferred magnitude, else the first; None for none."""
    return _preferred(event.magnitudes, event.preferred_magnitude_id)


def _focal_mechanism_of(event):
    """The preferred focal mechanism, else the first; None for none."""
    return _preferred(event.focal_mechanisms, event.preferred_focal_mechanism_id)


def _origin_ns(event) -> int | None:
    origin = _origin_of(event)
    if origin is None or origin.time is None:
        return None
    return origin.time._ns


# the columns of a table read from other tools' QuakeML, in order
FOREIGN_COLUMNS = (
    "event_id",
    "t_hypo",
    "origin_time_ns",
    "latitude",
    "longitude",
    "depth",
    "magnitude",
    "magnitude_type",
    "moment",
    "event_type",
    *ID_COLUMNS.values(),
)
_FOREIGN_FLOATS = ("latitude", "longitude", "depth", "magnitude", "moment")
_FOREIGN_TEXTS = ("magnitude_type", "event_type", *ID_COLUMNS.values())
_MISSING_ORIGIN = ("raise", "skip")


def _standard_fields(event) -> dict:
    """Column -> value of an event's standard QuakeML fields (None where absent).

    One origin (the preferred, else the first), one magnitude and one focal mechanism
    (likewise) per event; ``origin_time_ns`` is None when there is no origin with a time.
    """
    origin, mag, fm = _origin_of(event), _magnitude_of(event), _focal_mechanism_of(event)
    mt = None if fm is None else fm.moment_tensor

    def text(value):
        return None if value is None else str(value)

    def number(obj, name):
        value = None if obj is None else getattr(obj, name)
        return None if value is None else float(value)

    return {
        "origin_time_ns": _origin_ns(event),
        "latitude": number(origin, "latitude"),
        "longitude": number(origin, "longitude"),
        "depth": number(origin, "depth"),
        "magnitude": number(mag, "mag"),
        "magnitude_type": None if mag is None else text(mag.magnitude_type),
        "moment": number(mt, "scalar_moment"),
        "event_type": text(event.event_type),
        "resource_id": text(event.resource_id),
        "origin_id": None if origin is None else text(origin.resource_id),
        "magnitude_id": None if mag is None else text(mag.resource_id),
        "focal_mechanism_id": None if fm is None else text(fm.resource_id),
        "moment_tensor_id": None if mt is None else text(mt.resource_id),
    }


def _check_missing_origin(on_missing_origin, who: str) -> None:
    if on_missing_origin not in _MISSING_ORIGIN:
        raise ValueError(
            f"{who}: on_missing_origin={on_missing_origin!r}; expected 'raise' or 'skip'"
        )


def _events_with_origin(catalog, usable, on_missing_origin, who: str, stacklevel: int):
    """The events for which ``usable(event)`` holds, the others refused or skipped.

    Returns the kept events and the resource identifiers of the skipped ones; skipping
    warns with their count.
    """
    kept, skipped = [], []
    for k, event in enumerate(catalog):
        if usable(event):
            kept.append(event)
            continue
        if on_missing_origin == "raise":
            raise ValueError(
                f"{who}: event {k} ({event.resource_id}) has no origin with a time; "
                "expected one (on_missing_origin='skip' leaves such events out, with a "
                "warning)"
            )
        skipped.append(str(event.resource_id))
    if skipped:
        shown = ", ".join(skipped[:3]) + (", ..." if len(skipped) > 3 else "")
        warnings.warn(
            f"{who}: skipped {len(skipped)} of {len(catalog)} events that have no origin "
            f"time ({shown}); their resource ids are in attrs['skipped_without_origin']; "
            "on_missing_origin='raise' refuses such a file instead",
            UserWarning,
            stacklevel=stacklevel,
        )
    return kept, skipped


def from_obspy(catalog, on_missing_origin: str = "skip") -> pd.DataFrame:
    """Convert an ObsPy ``Catalog`` (from :func:`to_obspy` or a QuakeML file) to a table.

    Catalogues written by labquake come back with every column, dtype, unit and
    ``attrs``.  Others (QuakeML from other tools) give one row per event, in the
    catalogue's order, with the standard fields of its preferred origin, magnitude and
    focal mechanism (else the first of each): ``event_id``, ``t_hypo`` [s from the
    earliest origin, recorded as ``attrs["time_origin"]``], ``origin_time_ns`` (the exact
    origin time, int64 ns since 1970-01-01T00:00:00Z), ``latitude`` [degrees_north],
    ``longitude`` [degrees_east], ``depth`` [m], ``magnitude``, ``magnitude_type`` (as
    the file gives it: ML, mb, MLv, ...), ``moment`` [N m], ``event_type`` and the
    resource identifiers ``resource_id`` (the event's), ``origin_id``, ``magnitude_id``,
    ``focal_mechanism_id``, ``moment_tensor_id``; missing values are NaN.  Units are in
    ``attrs["units"]``, the catalogue's identifier in ``attrs["catalog_resource_id"]``.

    Parameters
    ----------
    catalog : obspy.core.event.Catalog
    on_missing_origin : {"skip", "raise"}, default "skip"
        What to do with an event that has no origin time (no origin, or one without a
        time), which a row cannot hold: "skip" leaves it out with a warning that counts
        such events, and lists their resource ids in ``attrs["skipped_without_origin"]``;
        "raise" refuses the catalogue with a ValueError naming the first one.

    Returns
    -------
    pandas.DataFrame

    Raises
    ------
    TypeError, ValueError
        Not a Catalog; a bad ``on_missing_origin``; an event without origin time under
        "raise"; an origin time an int64 nanosecond count cannot hold (before 1677 or
        after 2262); corrupt ``lq:`` metadata.
    """
    return _table(catalog, on_missing_origin, "from_obspy", stacklevel=3)


def _table(catalog, on_missing_origin, who: str, stacklevel: int) -> pd.DataFrame:
    """:func:`from_obspy` for caller ``who``.

    ``stacklevel`` is what a warning issued here would pass to point at the user's call
    (3 for a public function that calls this one); it grows by one per call inward.
    """
    from obspy.core.event import Catalog

    if not isinstance(catalog, Catalog):
        raise TypeError(f"{who}: expected an obspy Catalog; got {type(catalog).__name__}")
    _check_missing_origin(on_missing_origin, who)
    cat_extra = getattr(catalog, "extra", None) or {}
    if _lq(cat_extra, "columns") is None:
        return _from_foreign(catalog, on_missing_origin, who, stacklevel + 1)
    meta = _metadata(lambda name: (_lq(cat_extra, name) or {}).get("value"), who)
    t0_ns = meta[3]
    events, skipped = _events_with_origin(
        catalog,
        lambda e: _lq(getattr(e, "extra", None), "t_hypo") is not None or _origin_ns(e) is not None,
        on_missing_origin,
        who,
        stacklevel + 1,
    )
    fields = {}  # position -> standard fields of an event that lacks an lq: value

    def values_of(c):
        name, kind = c["name"], c["kind"]
        values = []
        for k, event in enumerate(events):
            item = _lq(getattr(event, "extra", None), name)
            if item is None:
                if k not in fields:
                    fields[k] = _standard_fields(event)
                values.append(_fallback_value(event, name, kind, t0_ns, k, fields[k], who))
                continue
            attrib = item.get("attrib") or {}
            if attrib.get("null") == "true":
                values.append(None)
            else:
                text = item.get("value")
                values.append("" if text is None and kind == "s" else text)
        return values

    table = _assemble(meta, values_of)
    if skipped:
        table.attrs["skipped_without_origin"] = skipped
    return table


def _fallback_value(event, name, kind, t0_ns, k, fields, who):
    """A column an event lacks (e.g. an event added by another tool): derive or refuse."""
    if name == "t_hypo":
        return repr((fields["origin_time_ns"] - t0_ns) / 10**9)
    if name == "event_id":
        return str(k)  # the schema's event_id: the row's position
    if name in fields:
        value = fields[name]
        if value is not None:
            return str(value) if kind in "iu" else repr(value) if kind == "f" else value
        if kind == "s" and name in _FOREIGN_TEXTS:
            return None  # a standard field the event does not have: missing
    if kind == "f":
        return None
    raise ValueError(
        f"{who}: event {k} ({event.resource_id}) has no lq:{name} value and it cannot "
        "be derived from standard QuakeML fields"
    )


def _from_foreign(catalog, on_missing_origin, who, stacklevel) -> pd.DataFrame:
    from obspy import UTCDateTime

    events, skipped = _events_with_origin(
        catalog, lambda e: _origin_ns(e) is not None, on_missing_origin, who, stacklevel + 1
    )
    rows = [_standard_fields(e) for e in events]
    ns = [row["origin_time_ns"] for row in rows]
    low, high = _INT64_NS
    for k, value in enumerate(ns):
        if not low <= value <= high:
            raise ValueError(
                f"{who}: event {events[k].resource_id} has origin time "
                f"{UTCDateTime(ns=value, precision=9)}; expected one between 1677-09-21 and "
                "2262-04-11, the instants that int64 nanoseconds (origin_time_ns) can hold "
                "(read_quakeml_catalog gives the ObsPy Catalog)"
            )
    t0 = min(ns) if ns else 0
    data = {
        "event_id": np.arange(len(rows), dtype=np.int64),
        "t_hypo": np.array([(v - t0) / 10**9 for v in ns], dtype=np.float64),
        "origin_time_ns": np.array(ns, dtype=np.int64),
    }
    for name in _FOREIGN_FLOATS:
        data[name] = np.array(
            [np.nan if row[name] is None else row[name] for row in rows], dtype=np.float64
        )
    for name in _FOREIGN_TEXTS:
        data[name] = pd.array([row[name] for row in rows], dtype="str")
    df = pd.DataFrame(data, columns=list(FOREIGN_COLUMNS))
    df.attrs = {
        "time_origin": str(UTCDateTime(ns=t0, precision=9)),
        "units": column_units(df.columns),
        "source": "QuakeML (no labquake extras)",
    }
    if catalog.resource_id is not None:
        df.attrs["catalog_resource_id"] = str(catalog.resource_id)
    if skipped:
        df.attrs["skipped_without_origin"] = skipped
    return df
