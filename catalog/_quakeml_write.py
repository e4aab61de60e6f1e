"""Direct QuakeML writer and its validation against ObsPy's QuakeML 1.2 schemas.

The writer emits, byte for byte, the document that ObsPy's QuakeML serializer makes of
``to_obspy(events, attrs)`` with ``nsmap={"lq": NAMESPACE}`` (tested; for a table with
standard QuakeML columns too, where its resource identifiers are valid QuakeML ones, which
ObsPy would otherwise prefix or warn about), without building one Python object per event
and field: the layout is fixed, so it is a template, and only the values are formatted.
Text is escaped as libxml2 escapes it.  Events are formatted, validated and written a
chunk at a time, so memory stays bounded.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from labquake._paths import partial_path, put_in_place, refuse_hdf5
from labquake.data_schema.catalog_io import in_schema_units

from ._quakeml_schema import (
    _BED_NS,
    _CATALOG_DESCRIPTION,
    _COORDINATES_NOTE,
    _EVENT_TYPE,
    _GEO_CATALOG_DESCRIPTION,
    _GEO_COORDINATES_NOTE,
    _METHOD_ID,
    _Q_NS,
    ID_COLUMNS,
    KEPT_ATTR,
    NAMESPACE,
    REFERENCE_SYSTEM_ID,
    KeptCatalog,
    _encode,
    _floats,
    _kept,
    _ns_of,
    _prepare,
    _row_id,
    _stf_duration,
    _texts,
)

_HEAD = (
    "<?xml version='1.0' encoding='utf-8'?>\n"
    f'<q:quakeml xmlns:lq="{NAMESPACE}" xmlns="{_BED_NS}" xmlns:q="{_Q_NS}">\n'
)
_TAIL = "  </eventParameters>\n</q:quakeml>\n"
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


class _Writer:
    """Formats the document of :func:`to_obspy` + ObsPy's serializer, a chunk at a time."""

    def __init__(self, events: pd.DataFrame, attrs, strict: bool = True):
        from lxml import etree

        import labquake

        prep = _prepare(events, attrs, "write_quakeml")
        self.prep, self.n = prep, len(events)
        p = prep.prefix
        if _QUAKEML_ID.fullmatch(f"{p}/event/0") is None:
            raise ValueError(f"write_quakeml: {p!r} is not a valid QuakeML identifier prefix")
        self.geo = prep.geographic
        # what ObsPy's schema refuses, found in either mode: refused under validation,
        # counted in a warning without it (as ObsPy's writer warns, once per file here)
        self.unplaced = []  # rows of a geographic origin without latitude or longitude
        if self.geo:
            missing = {n: np.isnan(np.asarray(prep.data[n], dtype=np.float64))
                       for n in ("latitude", "longitude")}  # fmt: skip
            self.unplaced = np.flatnonzero(missing["latitude"] | missing["longitude"]).tolist()
            self.no_latitude = missing["latitude"]
            if strict:
                self.refuse_positions()
        # resource identifiers from columns, escaped for an attribute and for a text
        self.ids = {}
        self.bad_ids = []  # (where, value) of every identifier the schema refuses
        for kind, name in ID_COLUMNS.items():
            values = prep.strings.get(name)
            if values is None:
                continue
            attr, text = [], []
            for row, value in enumerate(values):
                if value is None:
                    attr.append(None)
                    text.append(None)
                    continue
                where = f"{name!r} at row {row}"
                if _QUAKEML_ID.fullmatch(value) is None:
                    self.bad_ids.append((where, value))
                attr.append(_xml_attr(value, where))
                text.append(_xml_text(value, where))
            self.ids[kind] = (attr, text)
        if _QUAKEML_ID.fullmatch(prep.catalog_id) is None:
            where = "the catalogue's resource identifier (catalog_resource_id)"
            self.bad_ids.append((where, prep.catalog_id))
        if strict:
            self.refuse_ids()
        catalog_id = _xml_attr(prep.catalog_id, "the catalogue's resource identifier")
        self.types = {}  # event_type, magnitude_type: escaped text per row; None: no column
        for name in ("event_type", "magnitude_type"):
            values = prep.strings.get(name)
            self.types[name] = (
                None
                if values is None
                else [
                    None if v is None else _xml_text(v, f"{name!r} at row {row}")
                    for row, v in enumerate(values)
                ]
            )
        author = _xml_text(f"labquake {labquake.__version__}", "the labquake version")
        self.creation = {
            i: f"<creationInfo>\n{i}  <agencyID>labquake</agencyID>\n"
            f"{i}  <author>{author}</author>\n{i}</creationInfo>\n"
            for i in ("    ", "      ")
        }
        description = _GEO_CATALOG_DESCRIPTION if self.geo else _CATALOG_DESCRIPTION
        note = _GEO_COORDINATES_NOTE if self.geo else _COORDINATES_NOTE
        self.head = (
            _HEAD
            + f'  <eventParameters publicID="{catalog_id}">\n'
            + f"    <description>{description}</description>\n"
            + f'    <comment id="{p}/comment/coordinates">\n'
            + f"      <text>{_xml_text(note, 'the catalogue comment')}</text>\n"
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

    def refuse_positions(self) -> None:
        """Raise the :class:`QuakeMLValidityError` of origins without a position, if any."""
        if not self.unplaced:
            return
        row = self.unplaced[0]
        name = "latitude" if self.no_latitude[row] else "longitude"
        n = len(self.unplaced)
        count = f" ({n} origins have none)" if n > 1 else ""
        raise QuakeMLValidityError(
            f"{name!r} is nan (not given) at row {row}; QuakeML requires an origin position{count}",
            f"validate=False writes it as an empty <{name}/>, as ObsPy does, into a "
            "file ObsPy's schema refuses",
            "positions",
        )

    def refuse_ids(self, kept_bad=()) -> None:
        """Raise the :class:`QuakeMLValidityError` of invalid identifiers, if any: the
        table's, then ``kept_bad``, those of a kept catalogue's other objects."""
        if not self.bad_ids and not kept_bad:
            return
        if self.bad_ids:
            where, value = self.bad_ids[0]
            count = len(self.bad_ids)
            problem = (
                f"{where} is {value!r}, not a QuakeML resource identifier (smi:<authority>/"
                "<path>, or quakeml:...)"
                + (f"; {count} identifiers of the catalogue are not" if count > 1 else "")
            )
            if kept_bad:
                problem += f", and {_kept_ids_problem(kept_bad)}"
        else:
            problem = _kept_ids_problem(kept_bad, more=False)
        raise QuakeMLValidityError(
            problem,
            "rewrite_invalid_ids() makes valid smi:local/ ones and keeps the originals; "
            "validate=False writes them unchanged into a file that is not valid QuakeML",
            "ids",
        )

    def _id(self, kind: str, row: int, key: str) -> tuple[str, str]:
        """Resource identifier of object ``kind`` at ``row``, escaped (attribute, text)."""
        column = self.ids.get(kind)
        if column is not None and column[0][row] is not None:
            return column[0][row], column[1][row]
        generated = f"{self.prep.prefix}/{kind}/{key}"
        return generated, generated

    def events(self, a: int, b: int) -> tuple[list, list]:
        """The ``<event>`` elements of rows ``a:b`` and the layout of each."""
        prep, geo = self.prep, self.geo
        ns = _ns_of(prep.t0_ns, prep.t_hypo[a:b]) if prep.origin_ns is None else prep.origin_ns[a:b]
        times = _iso_times(ns)
        mags = _floats(prep.data, "magnitude", a, b)
        moments = _floats(prep.data, "moment", a, b)
        if geo:
            lats = _coordinates("latitude", _floats(prep.data, "latitude", a, b))
            lons = _coordinates("longitude", _floats(prep.data, "longitude", a, b))
        depths = _floats(prep.data, "depth", a, b)
        event_types, mag_types = self.types["event_type"], self.types["magnitude_type"]
        lq = []
        for c, (start, end, null) in zip(prep.columns, self.elements, strict=True):
            texts = _column_texts(prep.data[c["name"]][a:b], c["kind"], c["name"], a)
            lq.append([null if t is None else start + t + end for t in texts])
        blocks = ["".join(parts) for parts in zip(*lq, strict=True)] if lq else [""] * (b - a)
        creation = self.creation["      "]
        out, layouts = [], []
        for k in range(b - a):
            row = a + k
            key = self.keys[row].replace("&", "&amp;")
            event_id, _ = self._id("event", row, key)
            origin_attr, origin_text = self._id("origin", row, key)
            has_mag = np.isfinite(mags[k])
            has_fm = np.isfinite(moments[k])
            has_depth = np.isfinite(depths[k])
            dur = _stf_duration(prep.data, row) if has_fm else None
            has_stf = dur is not None
            event_type = _EVENT_TYPE if event_types is None and not geo else None
            if event_types is not None:
                event_type = event_types[row]
            mag_type = "Mw" if mag_types is None else mag_types[row]
            parts = [
                f'    <event publicID="{event_id}">\n'
                f"      <preferredOriginID>{origin_text}</preferredOriginID>\n"
            ]
            if has_mag:
                mag_attr, mag_text = self._id("magnitude", row, key)
                parts.append(f"      <preferredMagnitudeID>{mag_text}</preferredMagnitudeID>\n")
            if has_fm:
                fm_attr, fm_text = self._id("focalmechanism", row, key)
                parts.append(
                    f"      <preferredFocalMechanismID>{fm_text}</preferredFocalMechanismID>\n"
                )
            if event_type is not None:
                parts.append(f"      <type>{event_type}</type>\n")
            if not geo:
                parts.append(
                    "      <description>\n"
                    f"        <text>labquake laboratory event {key}</text>\n"
                    "        <type>earthquake name</type>\n"
                    "      </description>\n"
                    f"      {creation}"
                )
            parts.append(
                f'      <origin publicID="{origin_attr}">\n'
                f"        <time>\n          <value>{times[k]}</value>\n        </time>\n"
            )
            if geo:
                parts.append(lats[k] + lons[k])
            else:
                parts.append(
                    "        <latitude>\n          <value>0.0</value>\n        </latitude>\n"
                    "        <longitude>\n          <value>0.0</value>\n        </longitude>\n"
                )
            if has_depth:
                parts.append(
                    f"        <depth>\n          <value>{depths[k]!r}</value>\n        </depth>\n"
                )
            if not geo:
                parts.append(
                    f"        <referenceSystemID>{REFERENCE_SYSTEM_ID}</referenceSystemID>\n"
                    f"        <methodID>{_METHOD_ID}</methodID>\n"
                    "        <type>hypocenter</type>\n"
                    "        <evaluationMode>automatic</evaluationMode>\n"
                )
            parts.append("      </origin>\n")
            if has_mag:
                parts.append(
                    f'      <magnitude publicID="{mag_attr}">\n'
                    f"        <mag>\n          <value>{mags[k]!r}</value>\n        </mag>\n"
                )
                if mag_type is not None:
                    parts.append(f"        <type>{mag_type}</type>\n")
                if not geo:
                    parts.append(
                        f"        <originID>{origin_text}</originID>\n"
                        "        <evaluationMode>automatic</evaluationMode>\n"
                    )
                parts.append("      </magnitude>\n")
            if has_fm:
                mt_attr, _ = self._id("momenttensor", row, key)
                stf = (
                    "          <sourceTimeFunction>\n"
                    "            <type>unknown</type>\n"
                    f"            <duration>{dur!r}</duration>\n"
                    "          </sourceTimeFunction>\n"
                    if has_stf
                    else ""
                )
                parts.append(
                    f'      <focalMechanism publicID="{fm_attr}">\n'
                    f'        <momentTensor publicID="{mt_attr}">\n'
                    f"          <derivedOriginID>{origin_text}</derivedOriginID>\n"
                    "          <scalarMoment>\n"
                    f"            <value>{moments[k]!r}</value>\n"
                    f"          </scalarMoment>\n{stf}"
                    "        </momentTensor>\n"
                    "      </focalMechanism>\n"
                )
            parts.append(blocks[k])
            parts.append("    </event>\n")
            out.append("".join(parts))
            layouts.append(
                (
                    bool(has_mag),
                    bool(has_fm),
                    has_stf,
                    bool(has_depth),
                    event_type is not None,
                    has_mag and mag_type is not None,
                )
            )
        return out, layouts


def _coordinates(tag: str, values: list) -> list:
    """The origin's ``<latitude>`` or ``<longitude>`` of each value; a position not given
    (NaN) is an empty element, as ObsPy writes None."""
    return [
        f"        <{tag}>\n          <value>{v!r}</value>\n        </{tag}>\n"
        if np.isfinite(v)
        else f"        <{tag}/>\n"
        for v in values
    ]


class QuakeMLValidityError(ValueError):
    """A catalogue holds what ObsPy's QuakeML schema refuses: a resource identifier that
    is not a QuakeML one, or a geographic origin without a position.

    ``problem`` says what and where (the first, and how many); ``hint`` how to write the
    file anyway; ``kind`` is ``"ids"`` or ``"positions"``.  The message is
    ``"write_quakeml: <problem>; <hint>"``.
    """

    def __init__(self, problem: str, hint: str, kind: str):
        super().__init__(f"write_quakeml: {problem}; {hint}")
        self.problem, self.hint = problem, hint
        self.kind = kind  # "ids" or "positions"


def refuse_invalid(events: pd.DataFrame, attrs=None) -> None:
    """Raise the :class:`QuakeMLValidityError` that :func:`write_quakeml` (validated) would
    raise for the table's own resource identifiers or origin positions, without writing
    anything: a command checks its input with it before its work.  (The identifiers of a
    kept catalogue's other objects are found when the file is written.)"""
    _Writer(in_schema_units(events, "write_quakeml"), attrs, strict=True)


def _unvalidated_warning(writer: _Writer, kept_bad=()) -> str | None:
    """The warning of a file written without validation that the schema would refuse."""
    parts = []
    if writer.bad_ids:
        where, value = writer.bad_ids[0]
        n = len(writer.bad_ids)
        parts.append(f"{n} resource identifier{'s are' if n > 1 else ' is'} not valid QuakeML "
                     f"(the first: {value!r}, {where})")  # fmt: skip
    if kept_bad:
        parts.append(_kept_ids_problem(kept_bad, more=bool(writer.bad_ids)))
    if writer.unplaced:
        n, row = len(writer.unplaced), writer.unplaced[0]
        parts.append(f"{n} origin{'s have' if n > 1 else ' has'} no latitude or longitude "
                     f"(the first: row {row}; written as empty elements)")  # fmt: skip
    if not parts:
        return None
    return (f"write_quakeml: not validated, and ObsPy's QuakeML schema refuses the file: "
            f"{' and '.join(parts)}; written unchanged")  # fmt: skip


# what the path of an identifier may hold (ObsPy's pattern), and its first character
_ID_PATH_BAD = re.compile(r"[^\w\-\.\*\(\)\+\?_~'=,;#/&]")
_ID_AUTHORITY = re.compile(r"[\w\d][\w\d\-\.\*\(\)_~']{2,}")


def rewrite_invalid_ids(events: pd.DataFrame, authority: str = "local") -> pd.DataFrame:
    """A copy of ``events`` whose resource identifiers are all valid QuakeML ones.

    Other tools' QuakeML (ObsPy's own test files among them) carries identifiers that the
    QuakeML 1.2 schema refuses: no authority (``smi:orig2``), an empty one
    (``smi://eu.emsc/unid``), characters outside the pattern (``...RMHP(60)>>ITAPER(3)``).
    Each such value of the columns ``resource_id``, ``origin_id``, ``magnitude_id``,
    ``focal_mechanism_id``, ``moment_tensor_id`` and of ``attrs["catalog_resource_id"]``
    becomes ``smi:<authority>/<path>``: the path is the value without its ``smi:`` or
    ``quakeml:`` scheme and leading slashes, every character the pattern does not allow
    replaced by ``_`` (``smi:orig2`` -> ``smi:local/orig2``).  ``local`` is ObsPy's
    authority for identifiers made up locally (its writer prefixes ``smi:local/`` where
    that is enough).  A value that would collide with another identifier of the table
    gets ``~2``, ``~3``... appended; equal values get equal identifiers, so references
    between objects stay consistent.

    Nothing is lost: the original of every rewritten value is kept in a column
    ``<column>_original`` (a text, missing where nothing changed; written as an ``lq:``
    element of the event, ``event.extra["resource_id_original"]`` in ObsPy) and in
    ``attrs["catalog_resource_id_original"]``.  Valid identifiers are left as they are;
    a table without invalid ones is returned as an unchanged copy.

    A table with a kept ObsPy catalogue (``attrs["obspy_catalog"]``, read from another
    tool's file) gets a new one whose identifiers are rewritten by the same rule and the
    same mapping (those of the columns as the columns', so rows still find their events),
    every one of its objects included; the originals of those no column holds are in
    ``attrs["kept_ids_original"]`` (new -> original; not counted in ``rewritten_ids``).

    Parameters
    ----------
    events : pandas.DataFrame
    authority : str
        Authority of the new identifiers (``smi:<authority>/...``) [local].

    Returns
    -------
    pandas.DataFrame
        The copy; ``attrs["rewritten_ids"]`` counts the column values and catalogue
        identifier rewritten (0: none).
    """
    if not isinstance(events, pd.DataFrame):
        raise TypeError(
            f"rewrite_invalid_ids: events must be a pandas.DataFrame; got {type(events).__name__}"
        )
    if not isinstance(authority, str) or _ID_AUTHORITY.fullmatch(authority) is None:
        raise ValueError(
            f"rewrite_invalid_ids: authority={authority!r} is not a QuakeML authority (3 or "
            "more letters, digits or -.*()_~' and starting with a letter or digit)"
        )
    out = events.copy()
    out.attrs = dict(events.attrs)
    columns = [c for c in ID_COLUMNS.values() if c in out.columns]
    catalog_id = out.attrs.get("catalog_resource_id")
    used = {v for c in columns for v in out[c].dropna().astype(str)}
    if catalog_id is not None:
        used.add(str(catalog_id))
    kept = _kept(events)
    if kept is not None:
        from ._quakeml_obspy import _resource_ids

        used.update(value.id for _, _, value, _ in _resource_ids(kept))
    used = {v for v in used if _QUAKEML_ID.fullmatch(v) is not None}
    mapping: dict = {}

    def new_id(value: str) -> str:
        if value in mapping:
            return mapping[value]
        path = re.sub(r"^(smi|quakeml):", "", value.strip()).lstrip("/")
        path = _ID_PATH_BAD.sub("_", path)
        candidate = f"smi:{authority}/{path}"
        if _QUAKEML_ID.fullmatch(candidate) is None:  # a first character the path refuses
            candidate = f"smi:{authority}/_{path}"
        unique, k = candidate, 1
        while unique in used:
            k += 1
            unique = f"{candidate}~{k}"
        used.add(unique)
        mapping[value] = unique
        return unique

    count = 0
    for name in columns:
        texts = _texts(out[name])
        bad = [v is not None and _QUAKEML_ID.fullmatch(v) is None for v in texts]
        if not any(bad):
            continue
        original_name = f"{name}_original"
        if original_name in out.columns:  # rewritten before: the first original is kept
            originals = _texts(out[original_name])
        else:
            originals = [None] * len(out)
        rewritten = list(texts)
        for row, is_bad in enumerate(bad):
            if is_bad:
                originals[row] = originals[row] if originals[row] is not None else texts[row]
                rewritten[row] = new_id(texts[row])
                count += 1
        out[name] = pd.array(rewritten, dtype="str")
        out[original_name] = pd.array(originals, dtype="str")
        if isinstance(out.attrs.get("units"), dict):  # a text, as the identifier's own
            units = out.attrs["units"] = dict(out.attrs["units"])
            units.setdefault(original_name, units.get(name, ""))
    if catalog_id is not None and _QUAKEML_ID.fullmatch(str(catalog_id)) is None:
        out.attrs.setdefault("catalog_resource_id_original", str(catalog_id))
        out.attrs["catalog_resource_id"] = new_id(str(catalog_id))
        count += 1
    if kept is not None:  # the same identifiers in the kept objects, and all the others
        import copy

        from ._quakeml_obspy import _map_ids

        in_columns = set(mapping)
        catalog = copy.deepcopy(kept)
        _map_ids(catalog, lambda v: v if _QUAKEML_ID.fullmatch(v) is not None else new_id(v))
        others = {new: old for old, new in mapping.items() if old not in in_columns}
        if others:
            out.attrs["kept_ids_original"] = {**out.attrs.get("kept_ids_original", {}), **others}
        out.attrs[KEPT_ATTR] = KeptCatalog(catalog)
    out.attrs["rewritten_ids"] = count
    return out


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


def write_quakeml(events: pd.DataFrame, path, attrs=None, validate=True, *,
                  overwrite: bool = True) -> Path:  # fmt: skip
    """Write a catalogue as QuakeML 1.2, validated against ObsPy's QuakeML schema.

    The file is the document ObsPy would write for ``to_obspy(events, attrs)`` (byte for
    byte), formatted directly and a chunk of events at a time, so memory stays bounded
    and 1e5 events take seconds instead of minutes.

    A table read from another tool's QuakeML keeps the ObsPy catalogue it was read from
    (``attrs["obspy_catalog"]``): the file is then ObsPy's serializer of that catalogue
    with the table written in (``to_obspy(events, attrs)``, see
    ``labquake.catalog.quakeml``), every event, origin, pick, uncertainty... of the file
    read kept, and validation checks the whole document against ObsPy's RelaxNG schema
    (the file read may hold what the schema refuses: the error names the event, and the
    element of it, that does), and also refuses identifiers of the kept objects that ObsPy
    cannot write as QuakeML ones.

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
        schema (ObsPy's full check, about 0.3 ms per event).  Either also refuses, with
        an error naming column, row and value, a resource identifier (``resource_id``
        ... columns, ``attrs["catalog_resource_id"]``) that is not a QuakeML one, and a
        geographic origin without latitude or longitude (NaN)
        (:class:`QuakeMLValidityError`, which counts them).  False: no check, and those
        are written unchanged (a NaN position as an empty element, as ObsPy writes it),
        with one ``UserWarning`` that counts them and names the first, as ObsPy's writer
        warns (once per identifier there).  :func:`rewrite_invalid_ids` makes a table's
        identifiers valid instead, keeping the originals.
    overwrite : bool
        Replace a file at ``path`` (default).  False: never (``FileExistsError``), not even
        one that another writer put there while this one wrote; the new file is then kept
        beside it, named in the error.

    Returns
    -------
    pathlib.Path

    Raises
    ------
    ValueError
        Bad table (as :func:`to_obspy`), an ``event_id`` that cannot be part of a
        resource identifier, a string XML cannot carry, an invalid identifier or a
        missing position under validation (:class:`QuakeMLValidityError`, a
        ``ValueError``), or a failed validation (naming the row); with a kept catalogue
        also two rows of one ``resource_id`` and a column named as another namespace's
        custom element of its event (as :func:`to_obspy`).  No file is left behind.
    """
    if validate not in (True, False, "relaxng"):
        raise ValueError(f"write_quakeml: validate={validate!r}; expected True, False or 'relaxng'")
    path = Path(path)
    if not overwrite and path.exists():
        raise FileExistsError(f"{str(path)!r} exists; pass overwrite=True to replace it")
    refuse_hdf5(path, "write_quakeml", "a QuakeML catalogue")
    events = in_schema_units(events, "write_quakeml")
    kept = _kept(events, attrs)
    if kept is not None:  # refused after the merge, which finds the kept objects' ids
        return _write_kept(events, attrs, kept, _Writer(events, attrs, strict=False), path,
                           validate, overwrite)  # fmt: skip
    writer = _Writer(events, attrs, strict=bool(validate))
    partial = partial_path(path)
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
    put_in_place(partial, path, exclusive=not overwrite)
    message = None if validate else _unvalidated_warning(writer)
    if message is not None:
        warnings.warn(message, UserWarning, stacklevel=2)
    return path


# ------------------------------------------------------------------ the kept catalogue


def _kept_ids_problem(kept_bad: list, more: bool = True) -> str:
    """What the identifiers of kept objects that ObsPy cannot write validly are: how many,
    the first and where (``more``: beside the table's)."""
    where, value = kept_bad[0]
    n = len(kept_bad)
    return (
        f"{n}{' more' if more else ''} identifier{'s' if n > 1 else ''} of the ObsPy objects "
        f"kept from the file read {'are' if n > 1 else 'is'} not valid QuakeML (the first: "
        f"{value!r}, at {where})"
    )


def _obspy_keeps_valid(value) -> bool:
    """Whether ObsPy's writer writes identifier ``value`` as a valid QuakeML one (as it is,
    or with the ``smi:local/`` it prefixes where that is enough)."""
    try:
        value.get_quakeml_uri_str()
    except ValueError:
        return False
    return True


def _write_kept(events, attrs, kept, writer: _Writer, path: Path, validate,
                overwrite: bool = True) -> Path:  # fmt: skip
    """:func:`write_quakeml` of a table with a kept catalogue: ObsPy's serializer of the
    kept catalogue with the table written in, checked whole against the RelaxNG schema."""
    from obspy.io.quakeml.core import Pickler

    from ._quakeml_obspy import _merged_catalog, _resource_ids

    catalog = _merged_catalog(writer.prep, events, attrs, kept, "write_quakeml", share=True)
    counted = {value for _, value in writer.bad_ids}  # the table's, counted already
    kept_bad = []  # (where, value) of the other identifiers ObsPy cannot write validly
    for _, _, value, where in _resource_ids(catalog):
        if value.id not in counted:
            counted.add(value.id)
            if not _obspy_keeps_valid(value):
                kept_bad.append((where, value.id))
    if validate:
        writer.refuse_positions()
        writer.refuse_ids(kept_bad)
    nsmap = {**(getattr(catalog, "nsmap", None) or {}), "lq": NAMESPACE}
    with warnings.catch_warnings():  # counted in one warning below
        warnings.filterwarnings("ignore", r".* is not a valid QuakeML URI", UserWarning)
        data = Pickler(nsmap=nsmap).dumps(catalog)
    if validate:
        _check_kept(data, writer)
    partial = partial_path(path)
    try:
        partial.write_bytes(data)
    except BaseException:
        partial.unlink(missing_ok=True)
        raise
    put_in_place(partial, path, exclusive=not overwrite)
    message = None if validate else _unvalidated_warning(writer, kept_bad)
    if message is not None:
        warnings.warn(message, UserWarning, stacklevel=3)
    return path


def _check_kept(data: bytes, writer: _Writer) -> None:
    """The whole document against ObsPy's RelaxNG; a failure names the first bad event."""
    from lxml import etree

    schema = _schema("rng")
    doc = etree.fromstring(data)
    if schema.validate(doc):
        return
    error = schema.error_log.last_error
    where = "the catalogue (outside its events)"
    params = doc.find(f"{{{_BED_NS}}}eventParameters")
    elements = [] if params is None else params.findall(f"{{{_BED_NS}}}event")
    if elements:
        at = params.index(elements[0])
        for element in elements:
            params.remove(element)
        if schema.validate(doc):  # the catalogue alone is valid: an event is not
            prep = writer.prep
            rows = {_row_key(prep, row): row for row in range(writer.n)}
            for element in elements:
                params.insert(at, element)
                if not schema.validate(doc):
                    error = schema.error_log.last_error
                    public_id = element.get("publicID")
                    row = rows.get(public_id)
                    where = (
                        f"the event of row {row} ({public_id})"
                        if row is not None
                        else f"the event {public_id} (kept from the file read, no row)"
                    )
                    where += _bad_child(doc, schema, element)
                    break
                params.remove(element)
    raise ValueError(
        f"write_quakeml: {where} fails the QuakeML 1.2 RelaxNG: {error}; validate=False "
        "writes the file unchecked, as ObsPy writes the catalogue"
    )


def _bad_child(doc, schema, event) -> str:
    """``", its <tag publicID=...>"`` of the first child element that fails ``schema`` in
    ``event`` on its own (RelaxNG names only the document's root); "" where none does."""
    from lxml import etree

    children = list(event)
    for child in children:
        event.remove(child)
    found = ""
    for child in children:
        event.append(child)
        valid = schema.validate(doc)
        event.remove(child)
        if not valid and isinstance(child.tag, str):
            public_id = child.get("publicID")
            found = f", its <{etree.QName(child).localname}" + (
                f' publicID="{public_id}">' if public_id is not None else ">"
            )
            break
    for child in children:
        event.append(child)
    return found


def _row_key(prep, row: int) -> str:
    return _row_id(prep, "event", row, str(prep.ids[row]))
