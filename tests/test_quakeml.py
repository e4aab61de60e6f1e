"""ObsPy / QuakeML export and import: exact round trips, validation, hostile XML."""

import gc
import io
import warnings
from fractions import Fraction

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from obspy import UTCDateTime, read_events
from obspy.io.quakeml.core import _validate

from labquake.catalog.cluster import cluster_events
from labquake.catalog.quakeml import (
    NAMESPACE,
    REFERENCE_SYSTEM_ID,
    from_obspy,
    read_quakeml,
    read_quakeml_catalog,
    to_obspy,
    write_quakeml,
)
from labquake.catalog.sequences import family_sequence
from labquake.data_schema import EVENT_COLUMNS, FAMILY_COLUMNS, validate_catalog

ORIGIN = "2024-05-01T12:00:00.000000001Z"
ORIGIN_NS = UTCDateTime("2024-05-01T12:00:00Z")._ns + 1


@pytest.fixture(scope="module")
def families():
    ev = family_sequence(25, seed=3)
    out = cluster_events(ev.drop(columns=["family_id", "role", "parent_id"]))
    out.attrs["time_origin"] = ORIGIN
    out.attrs["scene"] = "triaxial small"
    return out


def test_round_trip_in_memory_is_exact(families):
    back = from_obspy(to_obspy(families))
    pd.testing.assert_frame_equal(back, families, check_exact=True)
    assert back.attrs == families.attrs
    validate_catalog(back, families=True)


def test_written_file_validates_and_reads_back_exactly(families, tmp_path):
    path = write_quakeml(families, tmp_path / "events.xml")
    assert not (tmp_path / "events.xml.partial").exists()
    assert _validate(str(path)) is True  # ObsPy's QuakeML 1.2 RelaxNG schema
    # plain ObsPy reader: every column exact (t_hypo from its exact extra value)
    back = from_obspy(read_events(str(path)))
    pd.testing.assert_frame_equal(back, families, check_exact=True)
    assert back.attrs == families.attrs
    # labquake's safe reader: the same table
    pd.testing.assert_frame_equal(read_quakeml(path), families, check_exact=True)


def test_origin_time_is_time_origin_plus_t_hypo_to_the_nanosecond(families, tmp_path):
    path = write_quakeml(families, tmp_path / "events.xml")
    cat = read_quakeml_catalog(path)
    t = families["t_hypo"].to_numpy()
    for k, event in enumerate(cat):
        origin = event.preferred_origin()
        exact = ORIGIN_NS + Fraction(float(t[k])) * 10**9
        assert abs(origin.time._ns - exact) <= Fraction(1, 2)  # nearest nanosecond
        assert origin.reference_system_id == REFERENCE_SYSTEM_ID
        assert origin.latitude == 0.0 and origin.longitude == 0.0
    # ObsPy alone keeps microseconds: still within 1 µs
    plain = read_events(str(path))
    for k, event in enumerate(plain):
        exact = ORIGIN_NS + Fraction(float(t[k])) * 10**9
        assert abs(event.origins[0].time._ns - exact) <= 500


def test_standard_fields_hold_magnitude_moment_duration(families):
    cat = to_obspy(families)
    for k, event in enumerate(cat):
        assert event.preferred_magnitude().mag == families["magnitude"].iloc[k]
        assert event.preferred_magnitude().magnitude_type == "Mw"
        mt = event.preferred_focal_mechanism().moment_tensor
        assert mt.scalar_moment == families["moment"].iloc[k]
        assert mt.source_time_function.duration == families["duration"].iloc[k]
        x = event.extra["x_hypo"]
        assert x["namespace"] == NAMESPACE and x["attrib"]["units"] == "m"
        assert float(x["value"]) == families["x_hypo"].iloc[k]
        assert event.extra["role"]["value"] == families["role"].iloc[k]


def odd_table():
    """Every supported dtype, NaN/inf, missing strings, unknown columns, hostile text."""
    n = 4
    df = pd.DataFrame(
        {
            "event_id": np.arange(n, dtype=np.int64),
            "t_hypo": np.array([0.0, 1e-9 / 3, 5e-324, 12345.678901234567]),
            "x_hypo": np.array([np.nan, np.inf, -np.inf, -0.0]),
            "magnitude": np.array([np.nan, -7.2, -7.3, 1e300]),
            "moment": np.array([np.nan, 1.0, 2.0, np.nan]),
            "duration": np.array([1e-6, np.nan, -1.0, 0.0]),
            "score32": np.array([1.1, 2.2, 3.3, np.nan], dtype=np.float32),
            "count32": np.array([-(2**31), 0, 7, 2**31 - 1], dtype=np.int32),
            "big": np.array([2**63 - 1, -(2**63), 0, 1], dtype=np.int64),
            "small_u": np.array([0, 1, 254, 255], dtype=np.uint8),
            "flag": np.array([True, False, True, False]),
            "label": pd.array(["a", "", None, "<&>\"' ünïcode"], dtype="str"),
            "obj": pd.Series(["x", "y z", "", "tab\tnew"], dtype=object),
            "maybe": pd.array([1, None, 3, 4], dtype="Int64"),
        }
    )
    df.attrs = {"units": {"t_hypo": "s", "x_hypo": "m", "score32": "1"}, "note": [1, 2.5, None]}
    return df


def test_every_dtype_round_trips(tmp_path):
    df = odd_table()
    run = {"time_origin": "1999-12-31T23:59:59.999999999Z", "scene": "odd/scene"}
    back = from_obspy(to_obspy(df, attrs=run))
    pd.testing.assert_frame_equal(back, df, check_exact=True)
    assert back.attrs == {**df.attrs, **run}  # run attributes join the table's
    path = write_quakeml(df, tmp_path / "odd.xml", attrs=run)
    from_file = read_quakeml(path)
    pd.testing.assert_frame_equal(from_file, df, check_exact=True)
    assert np.signbit(from_file["x_hypo"].iloc[3])  # -0.0 kept
    assert from_file["t_hypo"].iloc[2] == 5e-324  # subnormal kept
    assert from_file.attrs["note"] == [1, 2.5, None]
    assert from_file.attrs["time_origin"] == "1999-12-31T23:59:59.999999999Z"


def test_the_file_s_time_origin_is_the_table_s_over_an_older_one_it_carries(families, tmp_path):
    """A catalogue whose own attributes carry an older time origin, written with another
    (``labquake export --time-origin``): read back, the table's origin is the file's, so
    that writing it again puts every event at the same instant (not 54 years earlier)."""
    stale = families.copy()
    stale.attrs = {**families.attrs, "time_origin": "1970-01-01T00:00:00Z"}
    run = {"time_origin": "2024-01-01T00:00:00+05:00"}
    first = [e.origins[0].time for e in to_obspy(stale, attrs=run).events]
    assert first[0].year == 2023  # 19:00 UTC on New Year's Eve
    for back in (read_quakeml(write_quakeml(stale, tmp_path / "a.xml", attrs=run)),
                 from_obspy(to_obspy(stale, attrs=run))):  # fmt: skip
        assert back.attrs["time_origin"] == "2024-01-01T00:00:00+05:00"
        assert [e.origins[0].time for e in to_obspy(back).events] == first
        pd.testing.assert_frame_equal(back, stale, check_exact=True)


def test_empty_catalogue_round_trips(families, tmp_path):
    empty = families.iloc[:0].copy()
    empty.attrs = dict(families.attrs)
    path = write_quakeml(empty, tmp_path / "empty.xml")
    back = read_quakeml(path)
    pd.testing.assert_frame_equal(back, empty, check_exact=True)
    assert list(back.columns) == list(families.columns)


@settings(max_examples=40, deadline=None)
@given(
    t=st.lists(
        st.floats(min_value=0.0, max_value=1e6, allow_nan=False, allow_subnormal=True),
        min_size=1,
        max_size=6,
    ),
    v=st.floats(allow_nan=True, allow_infinity=True),
)
def test_round_trip_property(t, v):
    n = len(t)
    df = pd.DataFrame(
        {
            "event_id": np.arange(n),
            "t_hypo": np.array(t),
            "x_hypo": np.full(n, v),
            "magnitude": np.full(n, v),
        }
    )
    buf = io.BytesIO()
    to_obspy(df).write(buf, format="QUAKEML", validate=True)
    buf.seek(0)
    back = from_obspy(read_events(buf))
    pd.testing.assert_frame_equal(back, df, check_exact=True)


def test_foreign_quakeml_keeps_the_standard_fields():
    cat = read_events()  # ObsPy's bundled example catalogue, no labquake extras
    df = from_obspy(cat)
    assert list(df.columns) == [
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
        "resource_id",
        "origin_id",
        "magnitude_id",
        "focal_mechanism_id",
        "moment_tensor_id",
    ]
    t0 = min(e.origins[0].time for e in cat)
    for k, e in enumerate(cat):
        origin, mag = e.origins[0], e.magnitudes[0]
        assert df["t_hypo"].iloc[k] == pytest.approx(origin.time - t0, abs=1e-9)
        assert df["origin_time_ns"].iloc[k] == origin.time._ns
        assert (df["latitude"].iloc[k], df["longitude"].iloc[k]) == (
            origin.latitude,
            origin.longitude,
        )
        assert df["depth"].iloc[k] == origin.depth
        assert df["magnitude"].iloc[k] == mag.mag
        assert df["magnitude_type"].iloc[k] == mag.magnitude_type  # mb, ML: not rewritten
        assert df["event_type"].iloc[k] == e.event_type
        assert df["resource_id"].iloc[k] == str(e.resource_id)
        assert df["origin_id"].iloc[k] == str(origin.resource_id)
        assert df["magnitude_id"].iloc[k] == str(mag.resource_id)
        assert pd.isna(df["focal_mechanism_id"].iloc[k]) and np.isnan(df["moment"].iloc[k])
    assert set(df["magnitude_type"]) == {"mb", "ML"}
    assert UTCDateTime(df.attrs["time_origin"]) == t0
    assert df.attrs["catalog_resource_id"] == str(cat.resource_id)
    assert df.attrs["units"]["latitude"] == "degrees_north"
    assert df.attrs["units"]["depth"] == "m" and df.attrs["units"]["origin_time_ns"] == "ns"


def test_bad_input_is_named(families):
    with pytest.raises(ValueError, match="no column 't_hypo'"):
        to_obspy(families.drop(columns="t_hypo"))
    bad = families.copy()
    bad.loc[2, "t_hypo"] = np.nan
    with pytest.raises(ValueError, match="'t_hypo' is nan at row 2"):
        to_obspy(bad)
    with pytest.raises(ValueError, match="time_origin='yesterday'"):
        to_obspy(families, attrs={"time_origin": "yesterday"})
    dt = families.assign(when=pd.Timestamp("2024-01-01"))
    with pytest.raises(ValueError, match="column 'when' has dtype datetime64"):
        to_obspy(dt)
    with pytest.raises(ValueError, match="not a valid XML element name"):
        to_obspy(families.rename(columns={"eta": "eta value"}))
    with pytest.raises(TypeError, match="expected an obspy Catalog"):
        from_obspy(families)


# ---------------------------------------------------------------- hostile and broken XML

SECRET = "LABQUAKE-SECRET-7f3a9c"


def quakeml_with(doctype: str, text: str) -> str:
    return (
        '<?xml version="1.0" encoding="utf-8"?>\n'
        f"{doctype}\n"
        '<q:quakeml xmlns="http://quakeml.org/xmlns/bed/1.2" '
        'xmlns:q="http://quakeml.org/xmlns/quakeml/1.2">\n'
        '  <eventParameters publicID="smi:local/cat">\n'
        '    <event publicID="smi:local/ev">\n'
        f"      <description><text>{text}</text></description>\n"
        "    </event>\n"
        "  </eventParameters>\n"
        "</q:quakeml>\n"
    )


def test_refuses_external_entity_without_reading_the_file(tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET)
    path = tmp_path / "xxe.xml"
    path.write_text(
        quakeml_with(f'<!DOCTYPE q:quakeml [<!ENTITY xxe SYSTEM "file://{secret}">]>', "&xxe;")
    )
    with pytest.raises(ValueError, match="document type declaration") as info:
        read_quakeml(path)
    assert SECRET not in str(info.value)
    # the same in UTF-16 and UTF-32 (byte-order mark), which a naive byte scan would miss
    for codec in ("utf-16", "utf-32"):
        doc = quakeml_with(
            f'<!DOCTYPE q:quakeml [<!ENTITY xxe SYSTEM "file://{secret}">]>', "&xxe;"
        )
        path.write_bytes(doc.replace('encoding="utf-8"', f'encoding="{codec}"').encode(codec))
        with pytest.raises(ValueError, match="document type declaration") as info:
            read_quakeml(path)
        assert SECRET not in str(info.value)
    # an external DTD (parameter-entity XXE) is refused the same way
    path.write_text(quakeml_with(f'<!DOCTYPE q:quakeml SYSTEM "file://{secret}">', "x"))
    with pytest.raises(ValueError, match="document type declaration") as info:
        read_quakeml(path)
    assert SECRET not in str(info.value)


def test_refuses_billion_laughs(tmp_path):
    ents = ['<!ENTITY lol0 "lol">']
    for i in range(1, 10):
        ents.append(f'<!ENTITY lol{i} "{f"&lol{i - 1};" * 10}">')
    path = tmp_path / "lol.xml"
    path.write_text(quakeml_with("<!DOCTYPE q:quakeml [" + "".join(ents) + "]>", "&lol9;"))
    import resource

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(ValueError, match="document type declaration"):
        read_quakeml(path)
    grown_kib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before
    assert grown_kib < 100_000  # 10^9 "lol"s would be 3 GB


def test_malformed_and_foreign_files_get_clear_errors(tmp_path, families):
    good = write_quakeml(families, tmp_path / "good.xml").read_text()
    cut = tmp_path / "cut.xml"
    cut.write_text(good[: len(good) // 2])
    with pytest.raises(ValueError, match=r"cut.xml' is not well-formed XML"):
        read_quakeml(cut)
    other = tmp_path / "other.xml"
    other.write_text('<?xml version="1.0"?><stationxml/>')
    with pytest.raises(ValueError, match="root element 'stationxml'"):
        read_quakeml(other)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        read_quakeml(tmp_path / "missing.xml")
    broken = tmp_path / "broken.xml"
    broken.write_text(good.replace('lq:columns>[{"name"', 'lq:columns>[{"nam', 1))
    with pytest.raises(ValueError, match="corrupt"):
        read_quakeml(broken)


def test_schema_columns_all_exported(families):
    cat = to_obspy(families)
    names = set(cat[0].extra)
    assert {c.name for c in EVENT_COLUMNS + FAMILY_COLUMNS} <= names


def test_parser_layer_refuses_doctype_on_its_own(tmp_path, monkeypatch):
    """Defence in depth: with the byte-level prolog check disabled, the locked-down parser
    still resolves no entity and the DOCTYPE is refused after parsing."""
    import labquake.catalog._quakeml_read as qr
    import labquake.catalog.quakeml as q

    secret = tmp_path / "secret.txt"
    secret.write_text(SECRET)
    path = tmp_path / "xxe.xml"
    path.write_text(
        quakeml_with(f'<!DOCTYPE q:quakeml [<!ENTITY xxe SYSTEM "file://{secret}">]>', "&xxe;")
    )
    monkeypatch.setattr(qr, "_declares_doctype", lambda path: False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with pytest.raises(ValueError, match="document type declaration") as info:
            q.read_quakeml(path)
        message = str(info.value)
        del info  # (the refusal's frames held the parser)
        gc.collect()
    assert SECRET not in message
    # the file is closed by the refusal, not left for the collector to find (its warning
    # would surface in whichever test runs next)
    assert not [w for w in caught if issubclass(w.category, ResourceWarning)]


def test_duplicated_event_ids_are_refused_before_writing(tmp_path):
    import pandas as pd

    from labquake.catalog import write_quakeml

    events = pd.DataFrame({"event_id": [0, 1, 1], "t_hypo": [0.1, 0.2, 0.3]})
    path = tmp_path / "dup.xml"
    with pytest.raises(ValueError, match=r"event_id 1 appears 2 times \(rows \[1, 2\]\)"):
        write_quakeml(events, path)
    assert not path.exists()
