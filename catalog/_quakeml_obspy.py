"""Catalogue table ⇄ ObsPy ``Catalog``, through ObsPy's event object model.

:func:`to_obspy` builds one ``Event`` per row in labquake's layout (described in
:mod:`labquake.catalog.quakeml`); :func:`from_obspy` rebuilds the table from the ``lq:``
extras, derives a column an event lacks from the standard fields, and gives a minimal
table for catalogues from other tools.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from ._quakeml_schema import (
    _CATALOG_DESCRIPTION,
    _COORDINATES_NOTE,
    _EVENT_TYPE,
    _METHOD_ID,
    NAMESPACE,
    REFERENCE_SYSTEM_ID,
    _assemble,
    _encode,
    _floats,
    _metadata,
    _prepare,
    _seconds_to_ns,
    _stf_duration,
)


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
    mags = _floats(data, "magnitude", 0, len(events))
    moments = _floats(data, "moment", 0, len(events))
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
            method_id=ResourceIdentifier(_METHOD_ID),
        )
        event = Event(
            resource_id=rid("event", key),
            event_type=_EVENT_TYPE,
            event_descriptions=[
                EventDescription(text=f"labquake laboratory event {key}", type="earthquake name")
            ],
            origins=[origin],
            preferred_origin_id=origin.resource_id,
            creation_info=creation,
        )
        if np.isfinite(mags[row]):
            magnitude = Magnitude(
                resource_id=rid("magnitude", key),
                mag=mags[row],
                magnitude_type="Mw",
                origin_id=origin.resource_id,
                evaluation_mode="automatic",
            )
            event.magnitudes = [magnitude]
            event.preferred_magnitude_id = magnitude.resource_id
        if np.isfinite(moments[row]):
            dur = _stf_duration(data, row)
            stf = None if dur is None else SourceTimeFunction(type="unknown", duration=dur)
            mt = MomentTensor(
                resource_id=rid("momenttensor", key),
                derived_origin_id=origin.resource_id,
                scalar_moment=moments[row],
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
        description=_CATALOG_DESCRIPTION,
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


def _magnitude_of(event):
    """The preferred magnitude, else the first; None for none."""
    return event.preferred_magnitude() or (event.magnitudes[0] if event.magnitudes else None)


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


def _fallback_value(event, name, kind, t0_ns, k):
    """A column an event lacks (e.g. an event added by another tool): derive or refuse."""
    if name == "t_hypo":
        ns = _origin_ns(event)
        if ns is not None:
            return repr((ns - t0_ns) / 1e9)
    if name == "magnitude":
        mag = _magnitude_of(event)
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
        mag = _magnitude_of(e)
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
