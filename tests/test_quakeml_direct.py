"""Direct QuakeML writer and reader: the same document and table as the ObsPy path."""

import io
import re
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from lxml import etree
from obspy import UTCDateTime, read_events
from obspy.io.quakeml.core import _validate

import labquake.catalog._quakeml_read as qr
import labquake.catalog._quakeml_schema as qs
import labquake.catalog._quakeml_write as qw
import labquake.catalog.quakeml as q
from labquake.catalog.cluster import cluster_events
from labquake.catalog.quakeml import (
    NAMESPACE,
    from_obspy,
    read_quakeml,
    read_quakeml_catalog,
    to_obspy,
    write_quakeml,
)
from labquake.catalog.sequences import family_sequence

from .test_quakeml import odd_table

ORIGIN = "2024-05-01T12:00:00.000000001Z"
RUN = {"time_origin": "1999-12-31T23:59:59.999999999Z", "scene": "odd/scene"}


@pytest.fixture(scope="module")
def families():
    ev = family_sequence(25, seed=3)
    out = cluster_events(ev.drop(columns=["family_id", "role", "parent_id"]))
    out.attrs["time_origin"] = ORIGIN
    return out


def obspy_document(events, attrs=None) -> bytes:
    """What write_quakeml wrote before the direct writer: ObsPy's serializer."""
    buf = io.BytesIO()
    to_obspy(events, attrs).write(buf, format="QUAKEML", nsmap={"lq": NAMESPACE})
    return buf.getvalue()


def xsd_valid(path) -> bool:
    return qw._schema("xsd").validate(etree.parse(str(path)))


@pytest.mark.parametrize("case", ["families", "odd", "empty", "minimal"])
@pytest.mark.parametrize("validate", [True, "relaxng", False])
def test_direct_writer_is_obspys_document_byte_for_byte(families, tmp_path, case, validate):
    # minimal: no event_id (keys are row numbers), magnitude, moment nor duration
    minimal = pd.DataFrame({"t_hypo": [0.5, 1e-3], "duration": [np.nan, "not a number"]})
    df, attrs = {
        "families": (families, None),
        "odd": (odd_table(), RUN),
        "empty": (families.iloc[:0], None),
        "minimal": (minimal, {"source": "a run/with spaces"}),
    }[case]
    path = write_quakeml(df, tmp_path / "events.xml", attrs=attrs, validate=validate)
    assert path.read_bytes() == obspy_document(df, attrs)
    assert _validate(str(path)) is True  # ObsPy's validator (RelaxNG), the whole file
    assert xsd_valid(path)


def test_chunk_boundaries_do_not_show(families, tmp_path, monkeypatch):
    monkeypatch.setattr(qw, "_CHUNK_EVENTS", 7)
    path = write_quakeml(families, tmp_path / "events.xml")
    assert path.read_bytes() == obspy_document(families)


def test_obspy_reads_the_direct_file_as_to_obspy_builds_it(families, tmp_path):
    path = write_quakeml(families, tmp_path / "events.xml")
    built = to_obspy(families)
    for reader in (read_events, read_quakeml_catalog):
        read = reader(str(path))
        assert len(read) == len(built) == len(families)
        assert read.resource_id == built.resource_id
        for name, item in built.extra.items():
            assert read.extra[name]["value"] == item["value"]
        for a, b in zip(read, built, strict=True):
            assert a.resource_id == b.resource_id and a.event_type == b.event_type
            oa, ob = a.preferred_origin(), b.preferred_origin()
            if reader is read_quakeml_catalog:
                assert oa.time._ns == ob.time._ns  # every nanosecond
            else:
                assert abs(oa.time._ns - ob.time._ns) <= 500  # ObsPy rounds to the µs
            assert (oa.latitude, oa.longitude) == (ob.latitude, ob.longitude)
            assert oa.reference_system_id == ob.reference_system_id
            assert a.preferred_magnitude().mag == b.preferred_magnitude().mag
            ma = a.preferred_focal_mechanism().moment_tensor
            mb = b.preferred_focal_mechanism().moment_tensor
            assert ma.scalar_moment == mb.scalar_moment
            assert ma.source_time_function.duration == mb.source_time_function.duration
            assert list(a.extra) == list(b.extra)
            for name, item in b.extra.items():
                got = a.extra[name]
                assert got["value"] == item["value"] and got["namespace"] == NAMESPACE
                assert dict(got["attrib"]) == item["attrib"]


def test_direct_reader_equals_obspy_reading_and_skips_obspy(families, tmp_path, monkeypatch):
    path = write_quakeml(families, tmp_path / "events.xml")
    via_obspy = from_obspy(read_events(str(path)))

    def refuse(path):
        raise AssertionError("the ObsPy path was taken")

    monkeypatch.setattr(qr, "read_quakeml_catalog", refuse)
    direct = read_quakeml(path)
    pd.testing.assert_frame_equal(direct, via_obspy, check_exact=True)
    pd.testing.assert_frame_equal(direct, families, check_exact=True)
    assert direct.attrs == via_obspy.attrs == families.attrs
    # origin times: ns-exact in the file (the table's t_hypo is its exact lq: value)
    cat = read_events(str(path))
    for k, value in enumerate(etree.parse(str(path)).iter(f"{{{qs._BED_NS}}}time")):
        ns = qs._iso_to_ns(value[0].text, "time")
        exact = qs._iso_to_ns(ORIGIN, "o") + Fraction(float(families["t_hypo"].iloc[k])) * 10**9
        assert abs(ns - exact) <= Fraction(1, 2)
        assert abs(cat[k].origins[0].time._ns - ns) <= 500


# ObsPy's example has ids it warns about when it writes them; labquake compares no times
# of different precision (ObsPy's deprecation warning, an error here)
@pytest.mark.filterwarnings("ignore:.*is not a valid QuakeML URI:UserWarning")
@pytest.mark.filterwarnings("error:Comparing UTCDateTime objects of different precision")
def test_foreign_and_irregular_files_fall_back_to_obspy(families, tmp_path, monkeypatch):
    calls = []
    real = qr.read_quakeml_catalog
    monkeypatch.setattr(qr, "read_quakeml_catalog", lambda p: calls.append(p) or real(p))
    # ObsPy's own example catalogue: no lq: elements
    foreign = tmp_path / "foreign.xml"
    read_events().write(str(foreign), format="QUAKEML")
    pd.testing.assert_frame_equal(
        q.read_quakeml(foreign), from_obspy(read_events(str(foreign))), check_exact=True
    )
    assert calls == [foreign]
    # a labquake file whose second event lost lq:x_hypo and lq:t_hypo (edited by hand)
    text = write_quakeml(families, tmp_path / "events.xml").read_text()
    events = text.split("<event ")
    events[2] = re.sub(r"\s*<lq:(x_hypo|t_hypo) [^>]*>[^<]*</lq:\w+>", "", events[2])
    edited = tmp_path / "edited.xml"
    edited.write_text("<event ".join(events))
    back = q.read_quakeml(edited)
    assert calls[-1] == edited
    pd.testing.assert_frame_equal(back, from_obspy(real(edited)), check_exact=True)
    assert np.isnan(back["x_hypo"].iloc[1])  # a float column without its value: NaN
    # t_hypo derived from the ns origin time: within 1 ns of the true value
    assert back["t_hypo"].iloc[1] == pytest.approx(families["t_hypo"].iloc[1], abs=1e-9)


def test_validation_failure_names_the_row_and_leaves_no_file(families, tmp_path, monkeypatch):
    monkeypatch.setattr(qw, "_EVENT_TYPE", "laboratory quake")  # not a QuakeML event type
    dest = tmp_path / "bad.xml"
    with pytest.raises(ValueError, match=r"row 0 \(event_id 0\) fails the QuakeML 1.2 XML Schema"):
        write_quakeml(families, dest)
    with pytest.raises(ValueError, match=r"row 0 .* fails the QuakeML 1.2 RelaxNG"):
        write_quakeml(families, dest, validate="relaxng")
    assert list(tmp_path.iterdir()) == []
    write_quakeml(families, dest, validate=False)  # no check: the invalid file is written
    assert _validate(str(dest)) is False and not xsd_valid(dest)


def test_relaxng_checks_one_event_of_each_layout(tmp_path, monkeypatch):
    seen = []
    real = qw._check
    monkeypatch.setattr(
        qw, "_check", lambda w, ev, row, kind: seen.append((kind, row)) or real(w, ev, row, kind)
    )
    write_quakeml(odd_table(), tmp_path / "odd.xml")
    # rows: no magnitude nor moment; magnitude + moment without duration (twice); no moment
    assert seen == [("xsd", 0), ("rng", 0), ("rng", 1), ("rng", 3)]


def test_writer_refuses_what_quakeml_cannot_hold(families, tmp_path):
    bad = families.assign(event_id=families["event_id"].astype(str))
    bad.loc[3, "event_id"] = "three four"
    with pytest.raises(ValueError, match=r"event_id 'three four' at row 3"):
        write_quakeml(bad, tmp_path / "a.xml")
    bad = families.assign(note=["ok"] * len(families))
    bad.loc[5, "note"] = "bell\x07"
    with pytest.raises(ValueError, match=r"column 'note' at row 5 holds the character '\\x07'"):
        write_quakeml(bad, tmp_path / "a.xml")
    with pytest.raises(ValueError, match="validate='yes'"):
        write_quakeml(families, tmp_path / "a.xml", validate="yes")
    with pytest.raises(ValueError, match="no column 't_hypo'"):
        write_quakeml(families.drop(columns="t_hypo"), tmp_path / "a.xml")
    assert list(tmp_path.iterdir()) == []


def test_parser_layer_refuses_billion_laughs_on_its_own(tmp_path, monkeypatch):
    """Defence in depth for the direct reader: with the byte-level check disabled, no
    entity is expanded and the DOCTYPE is refused after parsing."""
    import resource

    from .test_quakeml import quakeml_with

    ents = ['<!ENTITY lol0 "lol">']
    for i in range(1, 10):
        ents.append(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">')
    path = tmp_path / "lol.xml"
    path.write_text(quakeml_with("<!DOCTYPE q:quakeml [" + "".join(ents) + "]>", "&lol9;"))
    monkeypatch.setattr(qr, "_declares_doctype", lambda path: False)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    # refused by the DOCTYPE check after parsing, or already by libxml2's amplification
    # limit on the declarations: either way nothing is expanded
    with pytest.raises(ValueError, match=r"document type declaration|not well-formed XML"):
        q.read_quakeml(path)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 100_000  # KiB


@settings(max_examples=300, deadline=None)
@given(
    t=st.floats(allow_nan=False, allow_infinity=False, min_value=-1e9, max_value=1e9)
    | st.floats(allow_nan=False, allow_infinity=False, min_value=-1e-6, max_value=1e-6),
    t0=st.integers(-(2**62), 2**62),
)
def test_exact_nanoseconds_and_time_text(t, t0):
    ns = qw._ns_of(t0, np.array([t]))
    assert ns == [t0 + qs._seconds_to_ns(t)]
    assert qw._iso_times(ns) == [str(UTCDateTime(ns=ns[0], precision=9))]


def test_time_text_outside_numpy_range():
    ns = [UTCDateTime("0001-01-01T00:00:00.5Z")._ns, UTCDateTime("9999-12-31T23:59:59Z")._ns]
    assert qw._iso_times(ns) == ["0001-01-01T00:00:00.500000000Z", "9999-12-31T23:59:59.000000000Z"]


# characters XML can carry, with the ones that need escaping made likely
xml_text = st.text(
    st.characters(codec="utf-8").filter(lambda c: not qw._NOT_XML.match(c))
    | st.sampled_from(list("&<>\"'\r\n\t ]")),
    max_size=12,
)
finite_or_not = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)


@st.composite
def tables(draw):
    n = draw(st.integers(0, 5))
    col = lambda s: draw(st.lists(s, min_size=n, max_size=n))  # noqa: E731
    df = pd.DataFrame(
        {
            "event_id": np.array(
                draw(st.lists(st.integers(-(2**40), 2**40), min_size=n, max_size=n, unique=True)),
                dtype=np.int64,
            ),
            "t_hypo": np.array(col(st.floats(-1e6, 1e6, allow_subnormal=True)), dtype=float),
            "magnitude": np.array(col(finite_or_not), dtype=float),
            "moment": np.array(col(finite_or_not), dtype=float),
            "duration": np.array(col(finite_or_not), dtype=float),
            "f32": np.array(col(st.floats(width=32)), dtype=np.float32),
            "u16": np.array(col(st.integers(0, 2**16 - 1)), dtype=np.uint16),
            "flag": np.array(col(st.booleans()), dtype=bool),
            "label": pd.array(col(st.none() | xml_text), dtype="str"),
            "obj": pd.Series(col(xml_text), dtype=object),
            "maybe": pd.array(col(st.none() | st.integers(-5, 5)), dtype="Int64"),
        }
    )
    df.attrs = {
        "units": {"t_hypo": "s", "label": draw(xml_text), "f32": draw(xml_text)},
        "note": draw(xml_text),
    }
    return df


@settings(max_examples=60, deadline=None)
@given(df=tables(), origin=st.sampled_from([None, ORIGIN, "1969-07-20T20:17:40.123456789Z"]))
def test_property_same_document_and_exact_round_trip(tmp_path_factory, df, origin):
    attrs = None if origin is None else {"time_origin": origin, "scene": "prop"}
    path = tmp_path_factory.mktemp("prop") / "events.xml"
    write_quakeml(df, path, attrs=attrs, validate=True)
    assert path.read_bytes() == obspy_document(df, attrs)
    back = read_quakeml(path)
    pd.testing.assert_frame_equal(back, df, check_exact=True)
    pd.testing.assert_frame_equal(back, from_obspy(read_events(str(path))), check_exact=True)
