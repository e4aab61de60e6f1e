"""Catalogue table ⇄ ObsPy ``Catalog``, through ObsPy's event object model.

:func:`to_obspy` builds one ``Event`` per row in labquake's layout (described in
``labquake.catalog.quakeml``); :func:`from_obspy` rebuilds the table from the ``lq:``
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
from labquake.data_schema.catalog_io import in_schema_units

from ._quakeml_schema import (
    _CATALOG_DESCRIPTION,
    _COORDINATES_NOTE,
    _EVENT_TYPE,
    _GEO_CATALOG_DESCRIPTION,
    _GEO_COORDINATES_NOTE,
    _INT64_NS,
    _METHOD_ID,
    ID_COLUMNS,
    KEPT_ATTR,
    LAYOUT_KEPT,
    NAMESPACE,
    REFERENCE_SYSTEM_ID,
    KeptCatalog,
    _assemble,
    _encode,
    _kept,
    _metadata,
    _prepare,
    _row_float,
    _row_id,
    _seconds_to_ns,
    _stf_duration,
    check_standard_fields,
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

        A table read from QuakeML of other tools (:func:`from_obspy`,
        :func:`~labquake.catalog.read_quakeml`) keeps the ObsPy catalogue it was
        read from in ``attrs["obspy_catalog"]``: the result is then that catalogue with
        the table written into copies of its events (see
        ``labquake.catalog.quakeml``): each row into the event of its
        ``resource_id`` (its other origins, magnitudes, picks, amplitudes, uncertainties,
        comments... unchanged, a field the table changed overwritten), a row without
        such an event as a new event, and an event whose row is gone left out.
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
        names the column, the row and the value.  With a kept catalogue also: two rows
        with one resource identifier, or a column named as another namespace's custom
        element of the event it is written into.
    """
    events = in_schema_units(events, "to_obspy")
    kept = _kept(events, attrs)
    prep = _prepare(events, attrs, "to_obspy")
    if kept is not None:
        return _merged_catalog(prep, events, attrs, kept, "to_obspy")
    return _fresh_catalog(prep, [_fresh_event(prep, row) for row in range(len(events))])


def _creation():
    from obspy.core.event import CreationInfo

    import labquake

    return CreationInfo(agency_id="labquake", author=f"labquake {labquake.__version__}")


def _fresh_event(prep, row: int):
    """The Event of row ``row`` in labquake's layout (no kept event)."""
    from obspy import UTCDateTime
    from obspy.core.event import (
        Event,
        EventDescription,
        FocalMechanism,
        Magnitude,
        MomentTensor,
        Origin,
        ResourceIdentifier,
        SourceTimeFunction,
    )

    t0_ns, t_hypo, ids, data, geo = prep.t0_ns, prep.t_hypo, prep.ids, prep.data, prep.geographic
    mag = _row_float(prep, "magnitude", row)
    moment = _row_float(prep, "moment", row)
    mag_types = prep.strings.get("magnitude_type")
    event_types = prep.strings.get("event_type")
    key = str(ids[row])

    def rid(kind):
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
        event.creation_info = _creation()
    if mag is not None:
        magnitude = Magnitude(
            resource_id=rid("magnitude"),
            mag=mag,
            magnitude_type="Mw" if mag_types is None else mag_types[row],
        )
        if not geo:
            magnitude.origin_id = origin.resource_id
            magnitude.evaluation_mode = "automatic"
        event.magnitudes = [magnitude]
        event.preferred_magnitude_id = magnitude.resource_id
    if moment is not None:
        dur = _stf_duration(data, row)
        stf = None if dur is None else SourceTimeFunction(type="unknown", duration=dur)
        mt = MomentTensor(
            resource_id=rid("momenttensor"),
            derived_origin_id=origin.resource_id,
            scalar_moment=moment,
            source_time_function=stf,
        )
        fm = FocalMechanism(resource_id=rid("focalmechanism"), moment_tensor=mt)
        event.focal_mechanisms = [fm]
        event.preferred_focal_mechanism_id = fm.resource_id
    event.extra = _row_extra(prep, row)
    return event


def _row_extra(prep, row: int) -> dict:
    """The ``lq:`` custom elements of row ``row``: every column, in order."""
    extra = {}
    for c in prep.columns:
        text = _encode(prep.data[c["name"]][row], c["kind"])
        attrib = {"dtype": c["dtype"]}
        if c["units"] is not None:
            attrib["units"] = str(c["units"])
        if text is None:
            attrib["null"] = "true"
        extra[c["name"]] = {"value": text, "namespace": NAMESPACE, "attrib": attrib}
    return extra


def _fresh_catalog(prep, events: list):
    from obspy.core.event import Catalog, Comment, ResourceIdentifier

    geo = prep.geographic
    catalog = Catalog(
        events=events,
        resource_id=ResourceIdentifier(prep.catalog_id),
        description=_GEO_CATALOG_DESCRIPTION if geo else _CATALOG_DESCRIPTION,
        comments=[
            Comment(
                text=_GEO_COORDINATES_NOTE if geo else _COORDINATES_NOTE,
                resource_id=ResourceIdentifier(f"{prep.prefix}/comment/coordinates"),
            )
        ],
        creation_info=_creation(),
    )
    catalog.extra = {
        name: {"value": text, "namespace": NAMESPACE} for name, text in prep.catalog_extra
    }
    return catalog


# ------------------------------------------------------------------ the kept catalogue


def _resource_ids(obj, path: str = "catalog"):
    """``(owner, name, identifier, path)`` of every ResourceIdentifier in an ObsPy tree.

    ``obj`` is a Catalog, an event or any object of one; custom elements (``extra``) are
    not looked into (they hold text).  The list is made before it is returned, so the
    caller may replace identifiers as it goes; ``path()`` gives where one is
    (``"catalog.events[0].origins[1].method_id"``).
    """
    from obspy.core.event import Catalog, ResourceIdentifier
    from obspy.core.util import AttribDict

    out = []

    def walk(node, where):
        if isinstance(node, Catalog):
            items = [("resource_id", node.resource_id), ("comments", node.comments),
                     ("creation_info", node.creation_info), ("events", node.events)]  # fmt: skip
        else:
            items = vars(node).items()  # an AttribDict's items, without its lookups
        for name, value in items:
            if type(value) is ResourceIdentifier:
                out.append((node, name, value, (where, name)))
            elif type(value) is list:
                for k, item in enumerate(value):
                    if isinstance(item, AttribDict):
                        walk(item, (where, f"{name}[{k}]"))
            elif isinstance(value, AttribDict) and name != "extra":
                walk(value, (where, name))

    walk(obj, path)
    return [(node, name, value, _path_text(where)) for node, name, value, where in out]


def _path_text(where) -> str:
    parts = []
    while isinstance(where, tuple):
        where, name = where
        parts.append(name)
    return ".".join([where, *reversed(parts)])


def _map_ids(obj, new_of) -> None:
    """Replace, everywhere in ``obj``'s tree, each identifier ``i`` by ``new_of(i)``."""
    from obspy.core.event import ResourceIdentifier

    for owner, name, value, _ in _resource_ids(obj):
        new = new_of(value.id)
        if new != value.id:
            setattr(owner, name, ResourceIdentifier(new))


def _without_lq(extra) -> dict:
    """The custom elements of ``extra`` in namespaces other than labquake's, in order."""
    return {k: v for k, v in (extra or {}).items() if v.get("namespace") != NAMESPACE}


def _merged_catalog(prep, events: pd.DataFrame, attrs, kept, who: str, share: bool = False):
    """The kept catalogue with the table written in (see ``labquake.catalog.quakeml``).

    Each row is written into a deep copy of the kept event of its resource identifier (the
    ``resource_id`` column, else labquake's), or is a new event in labquake's layout; kept
    events that no row names are left out, but for those the table could not hold (no
    origin time) and still lists in ``attrs["skipped_without_origin"]``: they are written
    back unchanged, after the event that precedes them in the kept catalogue.  ``share``
    (a catalogue only serialized, never handed out): an event whose row changes none of
    its fields is a shallow copy that shares its objects with the kept one (ObsPy's deep
    copy costs more than its serializer), and events without a row are the kept ones.
    """
    import copy

    from obspy.core.event import Catalog, ResourceIdentifier

    n = len(events)
    keys = [str(v) for v in prep.ids]
    row_ids = [_row_id(prep, "event", row, keys[row]) for row in range(n)]
    first_row: dict = {}
    for row, value in enumerate(row_ids):
        if value in first_row:
            raise ValueError(
                f"{who}: rows {first_row[value]} and {row} have one resource identifier "
                f"{value!r}; expected one row per event of the catalogue read"
            )
        first_row[value] = row
    position = {str(e.resource_id): k for k, e in enumerate(kept.events)}
    out, placed = [], {}  # placed: kept position -> output position
    for row in range(n):
        k = position.get(row_ids[row])
        if k is None:
            out.append(_fresh_event(prep, row))
        else:
            placed[k] = len(out)
            event = kept.events[k]
            if share and not _row_changes(prep, row, event):
                shallow = type(event).__new__(type(event))  # no __setstate__: no rescoping
                shallow.__dict__.update(event.__dict__)
                out.append(_with_columns(prep, row, shallow, who))
            else:
                out.append(_merged_event(prep, row, copy.deepcopy(event), who))
    skipped = set(map(str, events.attrs.get("skipped_without_origin") or []))
    after: dict = {}  # output position (-1: the start) -> kept events without a row
    anchor = -1
    for k, event in enumerate(kept.events):
        if k in placed:
            anchor = placed[k]
        elif str(event.resource_id) in skipped:
            after.setdefault(anchor, []).append(event if share else copy.deepcopy(event))
    ordered = list(after.get(-1, []))
    for k, event in enumerate(out):
        ordered.append(event)
        ordered.extend(after.get(k, []))

    catalog = Catalog(events=ordered)
    given = {**events.attrs, **(attrs or {})}.get("catalog_resource_id")
    if given is None or str(given) == str(kept.resource_id):
        catalog.resource_id = copy.deepcopy(kept.resource_id)
    else:  # the table's, where it names another
        catalog.resource_id = ResourceIdentifier(str(given))
    catalog.description = kept.description
    catalog.comments = kept.comments if share else copy.deepcopy(kept.comments)
    catalog.creation_info = kept.creation_info if share else copy.deepcopy(kept.creation_info)
    extra = _without_lq(getattr(kept, "extra", None))
    for name, text in [*prep.catalog_extra, ("layout", LAYOUT_KEPT)]:
        if name in extra:
            raise ValueError(
                f"{who}: the catalogue read has a custom element {name!r} in namespace "
                f"{extra[name]['namespace']!r}; labquake's lq:{name} cannot be written beside "
                "it (ObsPy keeps one custom element per name)"
            )
        extra[name] = {"value": text, "namespace": NAMESPACE}
    catalog.extra = extra
    catalog.nsmap = dict(getattr(kept, "nsmap", None) or {})
    return catalog


def _chosen(event, items_name: str, preferred_name: str, kind: str, prep, row: int):
    """The object of ``event`` that row ``row`` describes, its identifier the table's.

    The one whose identifier the row's column (``origin_id``...) gives; where the column
    is missing, the one the reader took (the preferred, else the first).  Where the row
    names one the event does not have, the reader's object takes that identifier (every
    reference to it in the event follows), and where the row names another object of the
    event than the preferred one, the event's preference follows the table.  None where
    the event has no such object.
    """
    items = getattr(event, items_name)
    taken = _preferred(items, getattr(event, preferred_name))
    values = prep.strings.get(ID_COLUMNS[kind])
    wanted = None if values is None else values[row]
    if wanted is None:
        return taken
    for item in items:
        if str(item.resource_id) == wanted:
            if item is not taken:
                setattr(event, preferred_name, item.resource_id.id)
            return item
    if taken is not None:
        old = taken.resource_id.id
        _map_ids(event, lambda value: wanted if value == old else value)
    return taken


def _merged_event(prep, row: int, event, who: str):
    """Row ``row`` written into ``event`` (a copy of the kept one): the table wins.

    Each field the table holds (see :func:`_standard_fields`) is compared with what the
    reader took from the event and set only where they differ, so that an unchanged row
    leaves the event as it was read; objects the row needs and the event lacks are those
    of :func:`_fresh_event`.
    """
    import math

    from obspy import UTCDateTime
    from obspy.core.event import SourceTimeFunction

    fresh = None

    def new():
        nonlocal fresh
        if fresh is None:
            fresh = _fresh_event(prep, row)
        return fresh

    if "event_type" in prep.strings:
        value = prep.strings["event_type"][row]
        if event.event_type != value:
            event.event_type = value
    # origin: time, position, depth
    origin = _chosen(event, "origins", "preferred_origin_id", "origin", prep, row)
    if origin is None:
        origin = new().origins[0]
        event.origins.append(origin)
        event.preferred_origin_id = origin.resource_id.id
    t = float(prep.t_hypo[row])
    if prep.origin_ns is None:
        ns, slack = prep.t0_ns + _seconds_to_ns(t), math.ulp(t) * 5e8 + 1
    else:
        ns, slack = prep.origin_ns[row], 0
    if origin.time is None or abs(origin.time._ns - ns) > slack:
        origin.time = UTCDateTime(ns=ns, precision=9)
    names = ("latitude", "longitude", "depth") if prep.geographic else ("depth",)
    for name in names:
        if name in prep.data:
            _set_value(origin, name, _row_float(prep, name, row))
    # magnitude: value and type
    if "magnitude" in prep.data:
        mag = _row_float(prep, "magnitude", row)
        magnitude = _chosen(event, "magnitudes", "preferred_magnitude_id", "magnitude", prep, row)
        if mag is None:
            if magnitude is not None and not _same_value(magnitude.mag, None):  # removed
                event.magnitudes = [m for m in event.magnitudes if m is not magnitude]
                if str(event.preferred_magnitude_id) == str(magnitude.resource_id):
                    event.preferred_magnitude_id = None
        elif magnitude is None:
            magnitude = new().magnitudes[0]
            if magnitude.origin_id is not None:
                magnitude.origin_id = origin.resource_id.id
            event.magnitudes.append(magnitude)
            event.preferred_magnitude_id = magnitude.resource_id.id
        else:
            _set_value(magnitude, "mag", mag)
            if "magnitude_type" in prep.strings:
                value = prep.strings["magnitude_type"][row]
                if magnitude.magnitude_type != value:
                    magnitude.magnitude_type = value
    # focal mechanism: the moment tensor's scalar moment (and the lab duration)
    if "moment" in prep.data:
        moment = _row_float(prep, "moment", row)
        fm = _chosen(
            event, "focal_mechanisms", "preferred_focal_mechanism_id", "focalmechanism", prep, row
        )
        mt = None if fm is None else fm.moment_tensor
        values = prep.strings.get(ID_COLUMNS["momenttensor"])
        wanted = None if values is None else values[row]
        if mt is not None and wanted is not None and mt.resource_id.id != wanted:
            old = mt.resource_id.id
            _map_ids(event, lambda value: wanted if value == old else value)
        if moment is None:
            if mt is not None:
                _set_value(mt, "scalar_moment", None)
        elif fm is None:
            fm = new().focal_mechanisms[0]
            fm.moment_tensor.derived_origin_id = origin.resource_id.id
            event.focal_mechanisms.append(fm)
            event.preferred_focal_mechanism_id = fm.resource_id.id
        elif mt is None:
            fm.moment_tensor = mt = new().focal_mechanisms[0].moment_tensor
            mt.derived_origin_id = origin.resource_id.id
        else:
            _set_value(mt, "scalar_moment", moment)
            if "duration" in prep.data:
                duration = _stf_duration(prep.data, row)
                stf = mt.source_time_function
                if (None if stf is None else _float_or_none(stf.duration)) != duration:
                    if stf is None:
                        mt.source_time_function = SourceTimeFunction(
                            type="unknown", duration=duration
                        )
                    else:
                        stf.duration = duration
    return _with_columns(prep, row, event, who)


def _row_changes(prep, row: int, event) -> bool:
    """Whether :func:`_merged_event` could change ``event`` (else only its columns are
    written): a field of the row that differs from what the reader took, or may."""
    import math

    fields = _standard_fields(event)
    if "event_type" in prep.strings and prep.strings["event_type"][row] != fields["event_type"]:
        return True
    for name in ("origin_id", "magnitude_id", "focal_mechanism_id", "moment_tensor_id"):
        value = prep.strings[name][row] if name in prep.strings else None
        if value is not None and value != fields[name]:  # None: not given, the reader's
            return True
    t = float(prep.t_hypo[row])
    if prep.origin_ns is None:
        ns, slack = prep.t0_ns + _seconds_to_ns(t), math.ulp(t) * 5e8 + 1
    else:
        ns, slack = prep.origin_ns[row], 0
    if fields["origin_time_ns"] is None or abs(fields["origin_time_ns"] - ns) > slack:
        return True
    names = ["depth", "magnitude", "moment"]
    if prep.geographic:
        names += ["latitude", "longitude"]
    for name in names:
        if name in prep.data and not _same_value(fields[name], _row_float(prep, name, row)):
            return True
    if "magnitude" in prep.data and "magnitude_type" in prep.strings:
        if prep.strings["magnitude_type"][row] != fields["magnitude_type"]:
            return True
    return "duration" in prep.data and fields["moment"] is not None  # rare: not compared


def _same_value(old, new) -> bool:
    """Whether a field's value ``old`` (None or NaN: none) is the row's ``new`` (None: NaN)."""
    if old is None or old != old:
        return new is None
    return new is not None and float(old) == new


def _with_columns(prep, row: int, event, who: str):
    """``event`` with the row's columns as its ``lq:`` elements, after its other ones."""
    extra = _without_lq(getattr(event, "extra", None))
    for name, item in _row_extra(prep, row).items():
        if name in extra:
            raise ValueError(
                f"{who}: column {name!r} at row {row}: event {event.resource_id} has a custom "
                f"element {name!r} in namespace {extra[name]['namespace']!r}; rename the "
                "column (ObsPy keeps one custom element per name)"
            )
        extra[name] = item
    event.extra = extra
    return event


def _float_or_none(value):
    return None if value is None else float(value)


def _set_value(obj, name: str, value) -> None:
    """``obj.<name> = value`` where it differs (None: no value, nor its uncertainty; a NaN
    of the file is the table's NaN, so it stays)."""
    if _same_value(getattr(obj, name), value):
        return
    setattr(obj, name, value)
    if value is None and f"{name}_errors" in obj.keys():
        setattr(obj, f"{name}_errors", None)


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
    Such a table also keeps a deep copy of ``catalog`` in ``attrs["obspy_catalog"]``
    (``labquake.catalog.quakeml.KeptCatalog``), which :func:`to_obspy` and
    ``write_quakeml`` write the table into, so that nothing of the catalogue is lost (see
    ``labquake.catalog.quakeml``); so does a catalogue that labquake wrote that way
    (``lq:layout`` "kept").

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


def _table(catalog, on_missing_origin, who: str, stacklevel: int, copy=True) -> pd.DataFrame:
    """:func:`from_obspy` for caller ``who``.

    ``stacklevel`` is what a warning issued here would pass to point at the user's call
    (3 for a public function that calls this one); it grows by one per call inward.  A
    catalogue that the table does not rebuild (another tool's, or one written with
    ``lq:layout`` "kept") is kept in ``attrs["obspy_catalog"]``: a deep copy, or
    ``catalog`` itself where ``copy`` is false (a catalogue nobody else holds).
    """
    from obspy.core.event import Catalog

    if not isinstance(catalog, Catalog):
        raise TypeError(f"{who}: expected an obspy Catalog; got {type(catalog).__name__}")
    _check_missing_origin(on_missing_origin, who)
    cat_extra = getattr(catalog, "extra", None) or {}
    if _lq(cat_extra, "columns") is None:
        table = _from_foreign(catalog, on_missing_origin, who, stacklevel + 1)
    else:
        table = _lq_table(catalog, cat_extra, on_missing_origin, who, stacklevel + 1)
        if (_lq(cat_extra, "layout") or {}).get("value") != LAYOUT_KEPT:
            return table  # labquake's own layout: the table is the whole catalogue
        if not any(_lq_skipped(e) for e in catalog):  # the written table's list, stale
            table.attrs.pop("skipped_without_origin", None)
    if copy:
        import copy as _copy

        catalog = _copy.deepcopy(catalog)
    table.attrs[KEPT_ATTR] = KeptCatalog(catalog)
    return table


def _lq_skipped(event) -> bool:
    """Whether :func:`_lq_table` leaves ``event`` out (neither lq:t_hypo nor origin time)."""
    return _lq(getattr(event, "extra", None), "t_hypo") is None and _origin_ns(event) is None


def _lq_table(catalog, cat_extra, on_missing_origin, who: str, stacklevel: int):
    """The table of a catalogue with labquake's ``lq:`` metadata."""
    meta = _metadata(lambda name: (_lq(cat_extra, name) or {}).get("value"), who)
    t0_ns = meta[3]
    events, skipped = _events_with_origin(
        catalog, lambda e: not _lq_skipped(e), on_missing_origin, who, stacklevel + 1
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
    std = [fields[k] if k in fields else _standard_fields(e) for k, e in enumerate(events)]
    check_standard_fields(table, t0_ns, [f["origin_time_ns"] for f in std],
                          [f["magnitude"] for f in std], [f["moment"] for f in std], who,
                          stacklevel + 1)  # fmt: skip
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
