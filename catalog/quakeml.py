"""Catalogue ⇄ ObsPy ``Catalog`` ⇄ QuakeML 1.2, lossless for every column.

One :class:`obspy.core.event.Event` per row:

- ``Origin``: time = ``time_origin`` + ``t_hypo`` to the nanosecond (``UTCDateTime``
  with ``precision=9``); ``latitude = longitude = 0`` (placeholders, QuakeML requires
  them) with ``referenceSystemID = smi:labquake/reference-system/fault-line`` saying that
  the position is the lab along-fault coordinate ``x_hypo`` [m] kept in the event's
  extra attributes; ``originType = hypocenter``, ``evaluationMode = automatic``.
- ``Magnitude``: ``magnitude`` as ``Mw`` (or as ``magnitude_type``, see below);
  ``FocalMechanism/MomentTensor``:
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
:func:`read_quakeml` keeps the nanoseconds).

QuakeML from other tools (no labquake extras; 1.2, or 1.0 through ObsPy) gives one row per
event with the standard fields of its preferred origin, magnitude and focal mechanism:
``origin_time_ns`` (exact, int64 ns since 1970) beside ``t_hypo``, ``latitude``,
``longitude`` [degrees], ``depth`` [m], ``magnitude`` and ``magnitude_type`` (ML, mb, ...),
``moment``, ``event_type`` and the resource identifiers (``resource_id``, ``origin_id``,
``magnitude_id``, ``focal_mechanism_id``, ``moment_tensor_id``).  An event without origin
time is skipped with a warning that counts such events (``on_missing_origin="skip"``, the
default) or refused (``"raise"``).  These columns, where a table has them, replace
labquake's values on the way out: a table with ``latitude``/``longitude`` is written with
geographic origins and none of the lab conventions above, ``magnitude_type`` replaces Mw,
and the identifiers are written unchanged, so such a file round-trips through ObsPy.  A
labquake catalogue has none of them and is written as before.  Identifiers that the QuakeML
schema refuses (``smi:orig2``, ``smi://eu.emsc/unid``: some of ObsPy's own test files have
them) are refused under validation (:class:`QuakeMLValidityError`, counting them); with
``validate=False`` they are written unchanged with one warning that counts them, as ObsPy
writes them; :func:`rewrite_invalid_ids` replaces them with valid ``smi:local/...`` ones and
keeps each original in a ``<column>_original`` column (``labquake export --no-validate``,
``--rewrite-ids``).

:func:`write_quakeml` formats that document directly (byte for byte what ObsPy's
serializer makes of :func:`to_obspy`'s catalogue, tested) and validates it against
ObsPy's QuakeML 1.2 schemas; :func:`read_quakeml` reads files in labquake's layout
straight from the XML and hands any other QuakeML to ObsPy.  They are 20-30x faster than
the ObsPy object model at 1e4 events (``docs/families.md``).  A table with a kept
catalogue (below) is written by ObsPy's serializer instead.

**The whole file is kept.**  A table read from another tool's QuakeML (:func:`read_quakeml`,
:func:`from_obspy`) keeps the ObsPy ``Catalog`` it was read from in
``attrs["obspy_catalog"]`` (a :class:`KeptCatalog`, its ``catalog``), and
:func:`write_quakeml` and :func:`to_obspy` write the table into it: each row into a deep copy
of the kept event of its ``resource_id``, where only the fields the table holds (event type;
time, latitude, longitude and depth of the row's origin; value and type of its magnitude;
scalar moment of its moment tensor; the five identifiers) are written, and only where the
table's value differs from what the reader took; the event's other origins, magnitudes,
picks, arrivals, amplitudes, station magnitudes, focal mechanisms, uncertainties,
confidence levels, creation info, comments, descriptions, qualities, evaluation modes and
other namespaces' custom elements stay as read.  The columns are the ``lq:`` elements of
the layout above, after the event's other custom elements.  A row without a kept event is a new
event of the layout above; a kept event whose row is gone is left out, but for one the table
could not hold (no origin time), which is written back in its place while its id stays in
``attrs["skipped_without_origin"]``.  Such a file is ObsPy's serializer of that catalogue,
marked ``lq:layout`` "kept" so that :func:`read_quakeml` reads it through ObsPy and keeps
the catalogue again; what differs from ObsPy's reading of the original is listed, with the
reasons, in ``docs/families.md`` (tested on every QuakeML file of ObsPy's test data,
``tests/test_quakeml_whole.py``).

Why ``attrs`` and a handle: the catalogue must travel with the table through whatever the
user does with it (``copy``, ``assign``, ``iloc``, sorting, :func:`cluster_events`, which copy
``attrs``), and ``attrs`` is the one thing pandas carries along.  A registry keyed by event
ids or by table objects would lose it at the first derived frame, or keep catalogues alive
forever.  pandas deep-copies ``attrs`` into every derived frame and series (each column
access), so the handle's ``deepcopy`` returns itself: a reference is copied, not the
catalogue, which nothing changes in place (the writer copies the events it writes into).
The handle is a ``str`` that says what it holds, so JSON writers of ``attrs`` (CSV and
Parquet headers, pandas' ``to_parquet``) store that sentence instead of failing; such files
do not hold the catalogue, and a table read from them is written from its columns alone.
A file in labquake's own layout keeps nothing: its table is the whole file.

:func:`read_quakeml` parses with a locked-down parser and refuses any document type
declaration, so external entities (XXE) and entity expansion ("billion laughs") never
reach a parser that would resolve them, nor ObsPy.

Implementation: :mod:`._quakeml_schema` (the layout's names and column encoding, shared by
both directions, and the kept catalogue's handle), :mod:`._quakeml_obspy` (:func:`to_obspy`,
:func:`from_obspy`, the table written into a kept catalogue), :mod:`._quakeml_write` (direct
writer, the kept catalogue's writer, schema validation) and :mod:`._quakeml_read` (safe
parsing, direct reader, ObsPy fallback).
"""

from ._quakeml_obspy import from_obspy, to_obspy
from ._quakeml_read import read_quakeml, read_quakeml_catalog
from ._quakeml_schema import DEFAULT_TIME_ORIGIN as DEFAULT_TIME_ORIGIN
from ._quakeml_schema import KEPT_ATTR as KEPT_ATTR
from ._quakeml_schema import NAMESPACE, REFERENCE_SYSTEM_ID
from ._quakeml_schema import KeptCatalog as KeptCatalog
from ._quakeml_write import QuakeMLValidityError, rewrite_invalid_ids, write_quakeml

__all__ = [
    "NAMESPACE",
    "REFERENCE_SYSTEM_ID",
    "QuakeMLValidityError",
    "from_obspy",
    "read_quakeml",
    "read_quakeml_catalog",
    "rewrite_invalid_ids",
    "to_obspy",
    "write_quakeml",
]
