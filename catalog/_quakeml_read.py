"""Safe QuakeML reading: hostile-XML refusal, the direct reader, the ObsPy fallback.

Every path refuses a document type declaration on the raw bytes before any parser runs,
then parses with entities, DTDs and network off and refuses a DOCTYPE or a foreign root
found after parsing.  Files in labquake's layout are read straight from the XML
(:func:`_read_direct`); any other QuakeML is handed to ObsPy (:func:`read_quakeml_catalog`)
and converted with :func:`~labquake.catalog.from_obspy`.
"""

from __future__ import annotations

import re
from pathlib import Path

import pandas as pd

from ._quakeml_obspy import _table
from ._quakeml_schema import (
    _BED_NS,
    _ISO,
    _QUAKEML_ROOT,
    LAYOUT_KEPT,
    NAMESPACE,
    _assemble,
    _iso_to_ns,
    _metadata,
    check_standard_fields,
)

_DOCTYPE_REFUSED = (
    "has a document type declaration (<!DOCTYPE ...>); QuakeML needs none and it is "
    "refused for safety (external entities, entity expansion)"
)
# the parser layer: lxml resolves no entity, loads no DTD and uses no network
_PARSER_OPTIONS = {
    "resolve_entities": False,
    "load_dtd": False,
    "dtd_validation": False,
    "no_network": True,
    "huge_tree": False,
}
_NULL = object()  # an lq: element with null="true"
# the root of any QuakeML version: 1.2 is read directly or by ObsPy, others (1.0) by ObsPy
_ANY_QUAKEML_ROOT = re.compile(r"\{http://quakeml\.org/xmlns/quakeml/([^}]+)\}quakeml")


def _doctype_refused(path: Path) -> ValueError:
    return ValueError(f"read_quakeml: {str(path)!r} {_DOCTYPE_REFUSED}")


def _not_well_formed(path: Path, exc) -> ValueError:
    return ValueError(f"read_quakeml: {str(path)!r} is not well-formed XML: {exc}")


def _existing_file(path) -> Path:
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"read_quakeml: file {str(path)!r} does not exist")
    return path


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


def _refuse_declared_doctype(path: Path) -> None:
    """The byte-level layer: refuse a DOCTYPE before any parser sees the file."""
    if _declares_doctype(path):
        raise _doctype_refused(path)


def _refuse_doctype_or_foreign_root(tree, path: Path) -> None:
    """The parser layer: refuse a DOCTYPE found after parsing, or a root not QuakeML's."""
    if tree.docinfo.doctype or tree.docinfo.internalDTD is not None:
        raise _doctype_refused(path)
    root = tree.getroot()
    if not isinstance(root.tag, str) or _ANY_QUAKEML_ROOT.fullmatch(root.tag) is None:
        raise ValueError(
            f"read_quakeml: {str(path)!r} has root element {root.tag!r}; expected "
            f"{_QUAKEML_ROOT!r} (a QuakeML 1.2 document; QuakeML 1.0 is read through ObsPy)"
        )


def _safe_tree(path: Path):
    """Refuse DOCTYPE; parse with entities, DTDs and network off; return the tree."""
    from lxml import etree

    _refuse_declared_doctype(path)
    try:
        tree = etree.parse(str(path), etree.XMLParser(**_PARSER_OPTIONS))
    except etree.XMLSyntaxError as exc:
        raise _not_well_formed(path, exc) from None
    _refuse_doctype_or_foreign_root(tree, path)
    return tree


def _read_direct(path: Path) -> pd.DataFrame | None:
    """The table of a file in labquake's layout, read straight from the XML; else None.

    Labquake's layout: one ``eventParameters`` under the root carrying ``lq:columns``,
    and under it events whose ``lq:`` children are exactly the listed columns, in one
    order, each holding text only, and no ``lq:layout`` "kept" (ObsPy objects to keep, so
    ObsPy's to read).  Such a file gives what :func:`from_obspy` of ObsPy's
    reading gives (every value comes from the ``lq:`` elements), without building ObsPy
    objects.  The file is parsed incrementally (events are dropped once read) with the
    locked-down parser of :func:`_safe_tree`, after the same DOCTYPE refusal.
    """
    from lxml import etree

    _refuse_declared_doctype(path)
    event_tag, params_tag = f"{{{_BED_NS}}}event", f"{{{_BED_NS}}}eventParameters"
    lq = f"{{{NAMESPACE}}}"
    tags, cells = None, None  # lq: tags of the first event; per tag, the value of each event
    b = f"{{{_BED_NS}}}"
    standard = []  # per event: its first origin's time, magnitude and scalar moment (text)
    paths = (f"{b}origin/{b}time/{b}value", f"{b}magnitude/{b}mag/{b}value",
             f"{b}focalMechanism/{b}momentTensor/{b}scalarMoment/{b}value")  # fmt: skip
    # (the file opened here is closed when a refusal leaves the loop early, not whenever
    # the garbage collector finds the parser)
    fh = open(path, "rb")
    context = etree.iterparse(fh, events=("end",), tag=event_tag, **_PARSER_OPTIONS)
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
            standard.append([event.findtext(q) for q in paths])
            event.clear(keep_tail=True)
            while event.getprevious() is not None:
                del parent[0]
        root = context.root
    except etree.XMLSyntaxError as exc:
        raise _not_well_formed(path, exc) from None
    finally:
        fh.close()
    _refuse_doctype_or_foreign_root(root.getroottree(), path)
    if root.tag != _QUAKEML_ROOT:
        return None  # another QuakeML version: ObsPy's
    params = [el for el in root if el.tag == params_tag]
    if len(params) != 1 or params[0].getparent() is not root:
        return None
    texts = {}
    for child in params[0].iterchildren(f"{lq}*"):
        if len(child) or child.tag in texts:
            return None
        texts[child.tag] = child.text
    if f"{lq}columns" not in texts or texts.get(f"{lq}layout") == LAYOUT_KEPT:
        return None  # not labquake's layout, or ObsPy objects to keep: ObsPy's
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

    table = _assemble(meta, values_of)
    if standard:
        _check_standard_texts(table, meta[3], standard, path)
    return table


def _check_standard_texts(table, t0_ns: int, standard: list, path: Path) -> None:
    """:func:`check_standard_fields` of the texts the direct reader found."""

    def number(text):
        try:
            return None if text is None else float(text)
        except ValueError:
            return None

    def ns(text):
        try:
            return None if text is None else _iso_to_ns(text.strip(), "origin time")
        except ValueError:
            return None

    check_standard_fields(table, t0_ns, [ns(t) for t, _, _ in standard],
                          [number(m) for _, m, _ in standard],
                          [number(m0) for _, _, m0 in standard], "read_quakeml",
                          stacklevel=5)  # fmt: skip


def _event_namespace(root) -> str:
    """Namespace of the event elements (ObsPy's rule: that of the root's first child):
    QuakeML 1.2's BED namespace, the root's own in QuakeML 1.0."""
    from lxml import etree

    for child in root:
        if isinstance(child.tag, str):
            return etree.QName(child).namespace or ""
    return _BED_NS


def read_quakeml_catalog(path):
    """Read a QuakeML file safely into an ObsPy ``Catalog`` with nanosecond origin times.

    The file is first parsed with a parser that resolves no entities, loads no DTD and
    uses no network, and refused if it declares a document type; only then is it handed
    to ObsPy.  Origin times keep every fractional digit of the file (ObsPy alone rounds to
    the microsecond).  QuakeML 1.2 and whatever other version ObsPy reads (1.0).

    Raises
    ------
    FileNotFoundError, ValueError
        Missing file; malformed XML, DOCTYPE/entities, not QuakeML, or ObsPy cannot read it.
    """
    from lxml import etree
    from obspy import UTCDateTime
    from obspy.io.quakeml.core import Unpickler

    path = _existing_file(path)
    tree = _safe_tree(path)
    root = tree.getroot()
    version = _ANY_QUAKEML_ROOT.fullmatch(root.tag).group(1)
    times = {}
    bed = f"{{{_event_namespace(root)}}}"
    for origin in tree.iter(f"{bed}origin"):
        value = origin.find(f"{bed}time/{bed}value")
        if value is not None and value.text and _ISO.match(value.text.strip()):
            times[origin.get("publicID")] = value.text.strip()  # else ObsPy's reading
    try:
        catalog = Unpickler().loads(etree.tostring(tree))
    except Exception as exc:  # ObsPy raises many kinds on bad content
        raise ValueError(
            f"read_quakeml: ObsPy could not read {str(path)!r} (QuakeML {version}): {exc}"
        ) from None
    for event in catalog:
        for origin in event.origins:
            text = times.get(str(origin.resource_id))
            if text is not None:
                origin.time = UTCDateTime(ns=_iso_to_ns(text, "origin time"), precision=9)
    return catalog


def read_quakeml(path, on_missing_origin: str = "skip") -> pd.DataFrame:
    """Read a QuakeML file back into a catalogue table.

    Files in labquake's layout (from :func:`write_quakeml`) are read straight from the
    XML; any other QuakeML (1.2, or 1.0 where ObsPy reads it) goes through ObsPy,
    ``from_obspy(read_quakeml_catalog(path), on_missing_origin)``: one row per event with
    its standard fields (see :func:`~labquake.catalog.from_obspy`) and origin
    times exact to the nanosecond in ``origin_time_ns``.  Both paths give the table of
    ``from_obspy(obspy.read_events(path))`` (but for the nanoseconds), and both refuse
    document type declarations before parsing and parse with entities, DTDs and network
    off (see :func:`read_quakeml_catalog`).  The table of another tool's file keeps the
    ObsPy catalogue read in ``attrs["obspy_catalog"]``, and ``write_quakeml`` writes the
    table back into it: every origin, magnitude, pick, amplitude, uncertainty, comment,
    custom element... of the file is kept (see ``labquake.catalog.quakeml``); so does
    the table of a file written that way (``lq:layout`` "kept", read through ObsPy).

    Parameters
    ----------
    path : str or os.PathLike
    on_missing_origin : {"skip", "raise"}, default "skip"
        An event without origin time: left out with a warning that counts such events
        (their resource ids in ``attrs["skipped_without_origin"]``), or refused.

    Raises
    ------
    FileNotFoundError, ValueError
        Missing file; malformed XML, DOCTYPE/entities, not QuakeML, corrupt ``lq:``
        metadata, ObsPy cannot read it, a bad ``on_missing_origin``, or an event without
        origin time under "raise".
    """
    from ._quakeml_obspy import _check_missing_origin

    _check_missing_origin(on_missing_origin, "read_quakeml")
    path = _existing_file(path)
    table = _read_direct(path)
    if table is not None:
        return table
    catalog = read_quakeml_catalog(path)  # nobody else holds it: kept without a copy
    return _table(catalog, on_missing_origin, "read_quakeml", stacklevel=3, copy=False)
