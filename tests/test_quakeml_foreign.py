"""QuakeML written by other tools: standard fields kept, events without origin, exact times.

The reference files are ObsPy's own QuakeML test files (every ``tests/data/*.xml`` of the
installed ObsPy whose root is a QuakeML root: QuakeML 1.2 and 1.0).  Each goes through
``read_quakeml`` -> ``write_quakeml`` -> ObsPy, and what ObsPy reads back is compared with
what ObsPy reads from the original file, field by field of the table here, and through the
whole object tree in ``tests/test_quakeml_whole.py``.
"""

import calendar
import io
import json
import re
import warnings
from datetime import datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from lxml import etree
from obspy import UTCDateTime, read_events
from obspy.core.event import Event, Origin, ResourceIdentifier
from obspy.io.quakeml.core import _validate

from labquake.catalog.cluster import cluster_events
from labquake.catalog.quakeml import (
    NAMESPACE,
    QuakeMLValidityError,
    from_obspy,
    read_quakeml,
    read_quakeml_catalog,
    rewrite_invalid_ids,
    to_obspy,
    write_quakeml,
)
from labquake.catalog.sequences import family_sequence
from labquake.data_schema import (
    QUAKEML_COLUMNS,
    SchemaError,
    read_catalog,
    validate_catalog,
    write_catalog,
)

from ._obspy_quakeml import OBSPY, obspy_quakeml_files

# ObsPy's deprecation warning when times of different precision are compared: an error
NO_PRECISION_MIX = pytest.mark.filterwarnings(
    "error:Comparing UTCDateTime objects of different precision"
)


FILES = obspy_quakeml_files()
# a file whose kept objects the RelaxNG schema refuses (moment tensors with dataUsed alone)
SCHEMA_REFUSED = {"io/quakeml/tests/data/quakeml_1.2_data_used.xml"}


def exact_ns(text: str) -> int:
    """Nanoseconds since 1970 of an ISO time text, every digit kept (independent parser)."""
    match = re.fullmatch(r"(.{19})(?:\.(\d+))?(Z|[+-]\d\d:\d\d)?", text.strip())
    whole, frac, zone = match.groups()
    stamp = datetime.fromisoformat(whole + (zone or "+00:00").replace("Z", "+00:00"))
    seconds = calendar.timegm(stamp.utctimetuple())
    return seconds * 10**9 + int((frac or "").ljust(9, "0")[:9])


def origin_texts(path) -> dict:
    """publicID -> time text of every origin of the file, read with lxml alone."""
    root = etree.parse(str(path)).getroot()
    out = {}
    for origin in root.iter("{*}origin"):
        value = origin.find("{*}time/{*}value")
        if value is not None:
            out[origin.get("publicID")] = value.text
    return out


def chosen(items, wanted):
    """The object of ``items`` with resource id ``wanted``, else the first (the rule)."""
    for item in items:
        if wanted is not None and str(item.resource_id) == str(wanted):
            return item
    return items[0] if items else None


def valid_id(value) -> bool:
    """ObsPy's own test: would its writer keep the id as it is?"""
    try:
        return ResourceIdentifier(value).get_quakeml_uri_str() == value
    except ValueError:
        return False


def read_foreign(path, n_missing, total):
    """read_quakeml(path): one warning that counts the skipped events, pointing at the
    caller, and no warning of ObsPy's about comparing times of different precision."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        table = read_quakeml(path)
    assert [w for w in caught if "different precision" in str(w.message)] == []
    mine = [w for w in caught if str(w.message).startswith("read_quakeml:")]
    if n_missing:
        assert len(mine) == 1 and mine[0].category is UserWarning
        match = f"skipped {n_missing} of {total} events that have no origin time"
        assert re.search(match, str(mine[0].message))
        assert mine[0].filename == __file__  # the user's call, not labquake's insides
    else:
        assert mine == []
    return table


def test_obspys_quakeml_test_files_are_found():
    quakeml_dir = [f for f in FILES if f.startswith("io/quakeml/tests/data/")]
    assert len(quakeml_dir) >= 16, quakeml_dir
    assert "io/quakeml/tests/data/neries_events.xml" in FILES  # QuakeML 1.0


@NO_PRECISION_MIX
@pytest.mark.parametrize("name", FILES)
def test_obspy_file_round_trips_through_labquake(tmp_path, name):
    path = OBSPY / name
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # ObsPy on the files' own flaws
        ref = read_events(str(path))
    texts = origin_texts(path)
    kept = [e for e in ref if e.origins]
    missing = [str(e.resource_id) for e in ref if not e.origins]
    table = read_foreign(path, len(missing), len(ref))

    assert len(table) == len(kept)
    assert table.attrs.get("skipped_without_origin", []) == missing
    if missing:
        with pytest.raises(ValueError, match=r"event \d+ \(.*\) has no origin with a time"):
            read_quakeml(path, on_missing_origin="raise")

    out = tmp_path / "back.xml"
    ids = [v for c in ("resource_id", "origin_id", "magnitude_id") for v in table[c].dropna()]
    ids += [v for c in ("focal_mechanism_id", "moment_tensor_id") for v in table[c].dropna()]
    ids.append(table.attrs["catalog_resource_id"])
    positions = table[["latitude", "longitude"]].notna().all(axis=None)
    if name in SCHEMA_REFUSED:
        with pytest.raises(ValueError, match=r"fails the QuakeML 1\.2 RelaxNG"):
            write_quakeml(table, out)
        assert not out.exists()
        write_quakeml(table, out, validate=False)
    elif all(valid_id(v) for v in ids) and positions:
        write_quakeml(table, out)
        assert _validate(str(out)) is True
    else:  # what ObsPy's schema refuses: refused unless asked, then written unchanged
        match = "not a QuakeML resource identifier|requires an origin position"
        with pytest.raises(QuakeMLValidityError, match=match):
            write_quakeml(table, out)
        assert not out.exists()
        with pytest.warns(UserWarning, match="not validated, and ObsPy's QuakeML schema") as rec:
            write_quakeml(table, out, validate=False)
        assert len(rec) == 1 and rec[0].filename == __file__
        n_bad = sum(not valid_id(v) for v in ids)
        if n_bad:
            assert f"{n_bad} resource identifier" in str(rec[0].message)
        # or valid identifiers instead, every original kept beside its replacement
        fixed = rewrite_invalid_ids(table)
        assert fixed.attrs["rewritten_ids"] == n_bad
        for c in ("resource_id", "origin_id", "magnitude_id", "focal_mechanism_id"):
            for row in range(len(table)):
                was, now = table[c].iloc[row], fixed[c].iloc[row]
                if pd.isna(was) or valid_id(was):
                    assert now == was or (pd.isna(now) and pd.isna(was))
                else:
                    assert valid_id(now) and fixed[f"{c}_original"].iloc[row] == was
        if positions:
            fixed_out = write_quakeml(fixed, tmp_path / "fixed.xml")
            assert _validate(str(fixed_out)) is True
    # the direct reader gives the table back exactly (the origin-less events kept in the
    # file are skipped from the table again, and said so)
    if table.attrs.get("skipped_without_origin"):
        with pytest.warns(UserWarning, match="that have no origin time"):
            again = read_quakeml(out)
    else:
        again = read_quakeml(out)
    pd.testing.assert_frame_equal(again, table, check_exact=True)

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        back = read_events(str(out))  # ObsPy alone: microseconds
    back_ns = read_quakeml_catalog(out)
    # every event of the file, those without origin too (kept beside the table)
    assert len(back) == len(back_ns) == len(ref)
    assert [str(e.resource_id) for e in back] == [str(e.resource_id) for e in ref]
    by_id = {str(e.resource_id): (e, e_ns) for e, e_ns in zip(back, back_ns, strict=True)}
    for k, a in enumerate(kept):
        b, b_ns = by_id[str(a.resource_id)]
        assert b.event_type == a.event_type
        assert str(b.preferred_origin_id) == str(a.preferred_origin_id)  # as the file has it
        oa, ob = chosen(a.origins, a.preferred_origin_id), chosen(b.origins, b.preferred_origin_id)
        assert str(ob.resource_id) == str(oa.resource_id) == table["origin_id"].iloc[k]
        ns = exact_ns(texts[str(oa.resource_id)])
        assert table["origin_time_ns"].iloc[k] == ns
        ob_ns = chosen(b_ns.origins, b_ns.preferred_origin_id)
        assert ob_ns.time._ns == ns  # every nanosecond of the file
        assert abs(ob.time._ns - oa.time._ns) <= 500  # ObsPy rounds both to the µs
        assert (ob.latitude, ob.longitude, ob.depth) == (oa.latitude, oa.longitude, oa.depth)
        ma = chosen(a.magnitudes, a.preferred_magnitude_id)
        mb = chosen(b.magnitudes, b.preferred_magnitude_id)
        assert len(b.magnitudes) == len(a.magnitudes)
        if ma is None:
            assert mb is None
        else:
            assert (mb.mag, mb.magnitude_type) == (ma.mag, ma.magnitude_type)
            assert str(mb.resource_id) == str(ma.resource_id)
        fa = chosen(a.focal_mechanisms, a.preferred_focal_mechanism_id)
        fb = chosen(b.focal_mechanisms, b.preferred_focal_mechanism_id)
        assert len(b.focal_mechanisms) == len(a.focal_mechanisms)  # with a moment or not
        if fa is not None:
            assert str(fb.resource_id) == str(fa.resource_id)
            mt, mt_b = fa.moment_tensor, fb.moment_tensor
            assert (mt is None) == (mt_b is None)
            if mt is not None:
                assert str(mt_b.resource_id) == str(mt.resource_id)
                assert mt_b.scalar_moment == mt.scalar_moment
                assert str(mt_b.derived_origin_id) == str(mt.derived_origin_id)
        # no labquake conventions on another tool's event: its own, as the file has them
        assert (ob.reference_system_id, ob.method_id) == (oa.reference_system_id, oa.method_id)
        assert b.event_descriptions == a.event_descriptions
        assert (b.creation_info is None) == (a.creation_info is None)


@NO_PRECISION_MIX
def test_the_files_exercise_every_case():
    """Over ObsPy's files: events without origin (10 in ObsPy 1.5), magnitude types other
    than Mw, moments, depths, QuakeML 1.0; each counted once."""
    skipped = events = 0
    types, moments = set(), 0
    for name in FILES:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # the skips, ObsPy on the files
            warnings.filterwarnings("error", "Comparing UTCDateTime objects of different")
            table = read_quakeml(OBSPY / name)
            events += len(read_events(str(OBSPY / name)))
        skipped += len(table.attrs.get("skipped_without_origin", []))
        types |= set(table["magnitude_type"].dropna())
        moments += int(table["moment"].notna().sum())
    assert skipped >= 10 and events > skipped
    assert {"ML", "MS", "mb", "MLv"} <= types
    assert moments >= 1


# ------------------------------------------------------------ exact multi-year times

MULTI_YEAR = """<?xml version='1.0' encoding='utf-8'?>
<q:quakeml xmlns="http://quakeml.org/xmlns/bed/1.2" xmlns:q="http://quakeml.org/xmlns/quakeml/1.2">
  <eventParameters publicID="smi:example.org/catalog">
{events}  </eventParameters>
</q:quakeml>
"""
EVENT = """    <event publicID="smi:example.org/event/{k}">
      <preferredOriginID>smi:example.org/origin/{k}</preferredOriginID>
      <type>earthquake</type>
      <origin publicID="smi:example.org/origin/{k}">
        <time><value>{time}</value></time>
        <latitude><value>46.5</value></latitude>
        <longitude><value>7.25</value></longitude>
        <depth><value>4200.0</value></depth>
      </origin>
      <magnitude publicID="smi:example.org/magnitude/{k}">
        <mag><value>{mag}</value></mag>
        <type>{mtype}</type>
      </magnitude>
    </event>
"""
TIMES = [
    "2007-01-01T00:00:00Z",
    "2011-03-11T05:46:24.1200Z",  # 1.4e8 s later: float seconds lose the nanoseconds
    "2023-06-30T23:59:59.123456789Z",
    "2024-02-29T12:00:00.000000001+00:00",
]


def multi_year_file(tmp_path) -> Path:
    events = "".join(
        EVENT.format(k=k, time=t, mag=1.5 + k, mtype=["ML", "MLv", "mb", "Mwc"][k])
        for k, t in enumerate(TIMES)
    )
    path = tmp_path / "years.xml"
    path.write_text(MULTI_YEAR.format(events=events))
    return path


@NO_PRECISION_MIX
def test_multi_year_catalogue_is_exact_to_the_nanosecond(tmp_path):
    table = read_quakeml(multi_year_file(tmp_path))
    exact = [exact_ns(t) for t in TIMES]
    assert table["origin_time_ns"].tolist() == exact
    assert table["origin_time_ns"].dtype == np.int64
    # float seconds from the earliest origin cannot hold them: the reason for the column
    t0 = exact_ns(table.attrs["time_origin"])
    from_float = [t0 + round(float(t) * 1e9) for t in table["t_hypo"]]
    assert from_float != exact
    assert table["t_hypo"].tolist() == [(v - t0) / 10**9 for v in exact]  # nearest float
    out = write_quakeml(table, tmp_path / "back.xml")
    text = out.read_text()
    assert "<value>2011-03-11T05:46:24.120000000Z</value>" in text
    assert "<value>2024-02-29T12:00:00.000000001Z</value>" in text
    assert [o.time._ns for e in read_quakeml_catalog(out) for o in e.origins] == exact
    pd.testing.assert_frame_equal(read_quakeml(out), table, check_exact=True)
    assert table["magnitude_type"].tolist() == ["ML", "MLv", "mb", "Mwc"]
    assert [m.magnitude_type for e in read_events(str(out)) for m in e.magnitudes] == [
        "ML",
        "MLv",
        "mb",
        "Mwc",
    ]


@NO_PRECISION_MIX
@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_catalogue_files_keep_the_quakeml_columns(tmp_path, fmt):
    table = read_quakeml(multi_year_file(tmp_path))
    table.loc[1, "magnitude_type"] = np.nan  # a missing text
    back = read_catalog(write_catalog(table, tmp_path / f"events.{fmt}"))
    assert back["origin_time_ns"].dtype == np.int64
    assert back["origin_time_ns"].tolist() == table["origin_time_ns"].tolist()
    for c in table.columns:
        assert back[c].tolist() == table[c].tolist() or (
            back[c].isna().equals(table[c].isna())
            and back[c].dropna().tolist() == table[c].dropna().tolist()
        ), c
    assert back.attrs["units"] == table.attrs["units"]
    # and the file written from it is the file written from the table without the ObsPy
    # catalogue it keeps (but for the order of the attrs, which the catalogue file sorts):
    # the catalogue file holds a sentence in its place, not the catalogue
    assert "kept in memory" in back.attrs["obspy_catalog"]
    columns_only = table.copy()
    del columns_only.attrs["obspy_catalog"]
    a = write_quakeml(columns_only, tmp_path / "a.xml").read_text()
    b = write_quakeml(back, tmp_path / "b.xml").read_text()
    attrs = re.compile(r"<lq:attrs>(.*)</lq:attrs>")
    assert json.loads(attrs.search(a).group(1)) == json.loads(attrs.search(b).group(1))
    assert attrs.sub("", a) == attrs.sub("", b)


def test_an_all_missing_text_column_reads_back_as_text(tmp_path):
    table = read_quakeml(multi_year_file(tmp_path))
    table["focal_mechanism_id"] = pd.array([None] * len(table), dtype="str")
    back = read_catalog(write_catalog(table, tmp_path / "events.csv"))
    assert back["focal_mechanism_id"].isna().all()
    assert back["focal_mechanism_id"].dtype.kind != "f"


# ------------------------------------------------------------ labquake catalogues


@pytest.fixture(scope="module")
def families():
    ev = family_sequence(25, seed=3)
    out = cluster_events(ev.drop(columns=["family_id", "role", "parent_id"]))
    out.attrs["time_origin"] = "2024-05-01T12:00:00.000000001Z"
    return out


def test_labquake_catalogue_keeps_mw_and_its_layout(families, tmp_path):
    text = write_quakeml(families, tmp_path / "events.xml").read_text()
    assert text.count("<type>Mw</type>") == int(families["magnitude"].notna().sum())
    assert text.count("<type>other event</type>") == len(families)
    fault_line = "<referenceSystemID>smi:labquake/reference-system/fault-line<"
    assert text.count(fault_line) == len(families)
    assert "origin_time_ns" not in text  # no column the table does not have


def test_a_magnitude_type_column_is_written_as_is(families, tmp_path):
    typed = families.assign(magnitude_type=["ML"] * len(families))
    typed.loc[2, "magnitude_type"] = np.nan  # no type given: no <type> element
    path = write_quakeml(typed, tmp_path / "events.xml")
    cat = read_events(str(path))
    assert [e.magnitudes[0].magnitude_type for e in cat[:4]] == ["ML", "ML", None, "ML"]
    pd.testing.assert_frame_equal(read_quakeml(path), typed, check_exact=True)


def geographic(n=3):
    df = pd.DataFrame(
        {
            "event_id": np.arange(n, dtype=np.int64),
            "t_hypo": np.arange(n, dtype=float) * 86400.5,
            "latitude": np.linspace(-33.5, 46.25, n),
            "longitude": np.linspace(-179.5, 179.9, n),
            "depth": np.array([np.nan, 12e3, 0.0][:n]),
            "magnitude": np.array([2.5, np.nan, 6.1][:n]),
            "magnitude_type": pd.array(["ML", None, "Ms_20"][:n], dtype="str"),
            "moment": np.array([np.nan, np.nan, 1.6e18][:n]),
            "event_type": pd.array(["earthquake", None, "quarry blast"][:n], dtype="str"),
            "resource_id": pd.array([f"smi:example.org/ev&{k}" for k in range(n)], dtype="str"),
            "origin_id": pd.array(["smi:example.org/o?a=1&b=2", None, "quakeml:x.org/o/3"][:n]),
        }
    )
    df.attrs = {"time_origin": "2020-01-01T00:00:00Z", "catalog_resource_id": "smi:example.org/c"}
    return df


@pytest.mark.parametrize("validate", [True, "relaxng", False])
def test_geographic_table_is_obspys_document_byte_for_byte(tmp_path, validate):
    df = geographic()
    path = write_quakeml(df, tmp_path / "events.xml", validate=validate)
    buf = io.BytesIO()
    to_obspy(df).write(buf, format="QUAKEML", nsmap={"lq": NAMESPACE})
    assert path.read_bytes() == buf.getvalue()
    assert _validate(str(path)) is True
    cat = read_events(str(path))
    assert cat.resource_id == ResourceIdentifier("smi:example.org/c")
    assert str(cat[0].resource_id) == "smi:example.org/ev&0"
    assert str(cat[0].origins[0].resource_id) == "smi:example.org/o?a=1&b=2"
    assert str(cat[1].origins[0].resource_id).startswith("smi:labquake/")  # none given
    assert cat[1].event_type is None and cat[2].event_type == "quarry blast"
    assert cat[0].origins[0].depth is None and cat[1].origins[0].depth == 12e3
    assert cat[2].preferred_focal_mechanism().moment_tensor.scalar_moment == 1.6e18
    pd.testing.assert_frame_equal(read_quakeml(path), df, check_exact=True)


@NO_PRECISION_MIX
def test_event_added_by_another_tool(families):
    cat = to_obspy(families.iloc[:3])
    cat.events.append(Event(resource_id=ResourceIdentifier("smi:other.org/ev/no-origin")))
    with pytest.warns(
        UserWarning, match=r"skipped 1 of 4 events .*smi:other.org/ev/no-origin"
    ) as rec:
        back = from_obspy(cat)
    assert rec[0].filename == __file__
    assert back.attrs["skipped_without_origin"] == ["smi:other.org/ev/no-origin"]
    back.attrs.pop("skipped_without_origin")
    pd.testing.assert_frame_equal(back, families.iloc[:3], check_exact=True, check_like=False)
    with pytest.raises(ValueError, match=r"event 3 \(smi:other.org/ev/no-origin\) has no origin"):
        from_obspy(cat, on_missing_origin="raise")
    # a geographic catalogue: an added event's standard fields fill its row
    geo = to_obspy(geographic())
    time = UTCDateTime("2020-01-05T00:00:00.25Z")
    added = Origin(
        resource_id=ResourceIdentifier("smi:o.org/1"), time=time, latitude=1.5, longitude=2.5
    )
    geo.events.append(
        Event(
            resource_id=ResourceIdentifier("smi:o.org/e"), origins=[added], event_type="explosion"
        )
    )
    table = from_obspy(geo)
    row = table.iloc[3]
    assert (row["event_id"], row["latitude"], row["longitude"]) == (3, 1.5, 2.5)
    assert (row["resource_id"], row["origin_id"], row["event_type"]) == (
        "smi:o.org/e",
        "smi:o.org/1",
        "explosion",
    )
    assert row["t_hypo"] == (time._ns - UTCDateTime("2020-01-01")._ns) / 10**9
    assert pd.isna(row["magnitude_type"]) and np.isnan(row["depth"])


# ------------------------------------------------------------ clear errors


def test_bad_geographic_values_are_named(tmp_path):
    df = geographic()
    cases = [
        (df.drop(columns="longitude"), "has column 'latitude' but no 'longitude'"),
        (df.assign(latitude=[0.0, 91.0, 0.0]), r"'latitude' is 91.0 at row 1; expected in \[-90"),
        (df.assign(longitude=[0.0, 0.0, -np.inf]), r"'longitude' is -inf at row 2; expected fin"),
        (
            df.assign(depth=[0.0, np.inf, 0.0]),
            r"'depth' is inf at row 1; expected finite \(m\) or NaN",
        ),
        (
            df.assign(event_type=["earthquake", "quarry", None]),
            r"'event_type' is 'quarry' at row 1; expected a QuakeML event type",
        ),
        (df.assign(latitude=["a", "b", "c"]), r"column 'latitude' has dtype .*; expected float"),
    ]
    for bad, match in cases:
        with pytest.raises(ValueError, match=match):
            write_quakeml(bad, tmp_path / "a.xml")
        with pytest.raises(ValueError, match=match):
            to_obspy(bad)
    bad = df.assign(resource_id=["smi:example.org/ok", "not an id", "smi:x.org/y"])
    with pytest.raises(ValueError, match=r"'resource_id' at row 1 is 'not an id', not a QuakeML"):
        write_quakeml(bad, tmp_path / "a.xml")
    assert list(tmp_path.iterdir()) == []
    with pytest.warns(UserWarning, match=r"1 resource identifier is not valid QuakeML"):
        write_quakeml(bad, tmp_path / "a.xml", validate=False)  # asked for: written unchanged
    assert 'publicID="not an id"' in (tmp_path / "a.xml").read_text()
    # a position not given: refused under validation, else an empty element as ObsPy writes
    unplaced = df.assign(latitude=[0.0, np.nan, 1.0])
    with pytest.raises(ValueError, match=r"'latitude' is nan \(not given\) at row 1; QuakeML"):
        write_quakeml(unplaced, tmp_path / "b.xml")
    with pytest.warns(UserWarning, match=r"1 origin has no latitude or longitude"):
        path = write_quakeml(unplaced, tmp_path / "b.xml", validate=False)
    buf = io.BytesIO()
    to_obspy(unplaced).write(buf, format="QUAKEML", nsmap={"lq": NAMESPACE})
    assert path.read_bytes() == buf.getvalue()
    assert "<latitude/>" in path.read_text()
    pd.testing.assert_frame_equal(read_quakeml(path), unplaced, check_exact=True)


@NO_PRECISION_MIX
def test_origin_time_ns_must_agree_with_t_hypo(tmp_path):
    table = read_quakeml(multi_year_file(tmp_path))
    shifted = table.assign(t_hypo=table["t_hypo"] + 1.0)
    with pytest.raises(ValueError, match=r"'origin_time_ns' is \d+ at row 0 but time_origin"):
        write_quakeml(shifted, tmp_path / "a.xml")
    half = table.copy()
    half.loc[2, "origin_time_ns"] += 1000  # t_hypo (5e8 s) resolves 60 ns there
    with pytest.raises(ValueError, match="at row 2"):
        write_quakeml(half, tmp_path / "a.xml")
    # without the column, time_origin + t_hypo is the origin time again
    plain = table.drop(columns="origin_time_ns")
    cat = to_obspy(plain)
    assert abs(cat[1].origins[0].time._ns - table["origin_time_ns"].iloc[1]) <= 100
    with pytest.raises(ValueError, match="'origin_time_ns' has dtype float64"):
        to_obspy(table.assign(origin_time_ns=table["origin_time_ns"].astype(float)))


def test_origin_time_int64_cannot_hold_is_a_clear_error(tmp_path):
    path = tmp_path / "old.xml"
    events = EVENT.format(k=0, time="1600-02-19T12:00:00Z", mag=8.0, mtype="Mw")
    path.write_text(MULTI_YEAR.format(events=events))
    with pytest.raises(ValueError, match=r"origin time 1600-02-19T12:00:00.000000000Z; expected"):
        read_quakeml(path)
    assert len(read_quakeml_catalog(path)) == 1  # the ObsPy Catalog still reads


def test_on_missing_origin_is_checked(tmp_path):
    path = multi_year_file(tmp_path)
    with pytest.raises(ValueError, match="on_missing_origin='drop'; expected 'raise' or 'skip'"):
        read_quakeml(path, on_missing_origin="drop")
    with pytest.raises(ValueError, match="on_missing_origin=None"):
        from_obspy(read_quakeml_catalog(path), on_missing_origin=None)


def test_quakeml_1_0_that_obspy_cannot_read_is_a_clear_error(tmp_path):
    path = tmp_path / "old.xml"
    path.write_text(
        '<?xml version="1.0"?>\n<quakeml xmlns="http://quakeml.org/xmlns/quakeml/1.0">'
        "<notEventParameters/></quakeml>\n"
    )
    with pytest.raises(ValueError, match=r"ObsPy could not read .*old.xml' \(QuakeML 1.0\)"):
        read_quakeml(path)


def test_quakeml_columns_validate(families):
    table = families.assign(
        latitude=0.5,
        longitude=1.5,
        depth=np.nan,
        magnitude_type=pd.array(["ML"] * len(families), dtype="str"),
        origin_time_ns=np.arange(len(families), dtype=np.int64),
    )
    table.attrs["units"] = {
        **families.attrs["units"],
        **{c.name: c.units for c in QUAKEML_COLUMNS},
    }
    validate_catalog(table)
    with pytest.raises(SchemaError, match="column 'latitude' has units 'deg'"):
        bad = table.copy()
        bad.attrs["units"] = {**table.attrs["units"], "latitude": "deg"}
        validate_catalog(bad)
    with pytest.raises(SchemaError, match="column 'magnitude_type' has dtype int64; expected"):
        validate_catalog(table.assign(magnitude_type=1))
    with pytest.raises(SchemaError, match="column 'origin_time_ns' has dtype float64"):
        validate_catalog(table.assign(origin_time_ns=1.5))


# ------------------------------------------------------------ identifiers QuakeML refuses


def badly_named(n=4):
    """A geographic table with identifiers of the kinds other tools write and the schema
    refuses: no authority, an empty one, characters outside the pattern."""
    df = geographic(3)
    df = pd.concat([df, geographic(1)], ignore_index=True).iloc[:n]
    df["event_id"] = np.arange(n, dtype=np.int64)
    df["resource_id"] = pd.array(["smi:orig2", "smi://eu.emsc/unid", "smi:x.org/a>>b(1,2)",
                                  "smi:local/orig2"][:n], dtype="str")  # fmt: skip
    df["origin_id"] = pd.array(["smi:orig2", None, "smi:", "smi:ok.org/o/4"][:n], dtype="str")
    df.attrs = {"time_origin": "2020-01-01T00:00:00Z", "catalog_resource_id": "smi:cat",
                "units": {"resource_id": "", "origin_id": ""}}  # fmt: skip
    return df


def test_invalid_ids_are_refused_with_their_count(tmp_path):
    df = badly_named()
    with pytest.raises(QuakeMLValidityError) as info:
        write_quakeml(df, tmp_path / "a.xml")
    message = str(info.value)
    assert message.startswith("write_quakeml: 'resource_id' at row 0 is 'smi:orig2', not a")
    assert "6 identifiers of the catalogue are not" in message  # 3 events, 2 origins, catalog
    assert "rewrite_invalid_ids()" in message and "validate=False" in message
    assert isinstance(info.value, ValueError) and info.value.kind == "ids"
    assert list(tmp_path.iterdir()) == []


def test_unvalidated_file_is_written_unchanged_with_one_counting_warning(tmp_path):
    df = badly_named()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        path = write_quakeml(df, tmp_path / "a.xml", validate=False)
    assert [str(w.message) for w in caught] == [
        "write_quakeml: not validated, and ObsPy's QuakeML schema refuses the file: 6 resource "
        "identifiers are not valid QuakeML (the first: 'smi:orig2', 'resource_id' at row 0); "
        "written unchanged"
    ]
    assert caught[0].filename == __file__
    assert _validate(str(path)) is False
    text = path.read_text()
    assert 'publicID="smi://eu.emsc/unid"' in text
    assert 'publicID="smi:x.org/a&gt;&gt;b(1,2)"' in text
    pd.testing.assert_frame_equal(read_quakeml(path), df, check_exact=True)
    # a valid table: no warning without validation either
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        write_quakeml(geographic(), tmp_path / "b.xml", validate=False)


def test_rewritten_ids_are_valid_unique_and_keep_the_originals(tmp_path):
    df = badly_named()
    before = df.copy()
    fixed = rewrite_invalid_ids(df)
    pd.testing.assert_frame_equal(df, before)  # the input is left alone
    assert df.attrs["units"] == {"resource_id": "", "origin_id": ""}
    assert fixed.attrs["rewritten_ids"] == 6
    assert fixed["resource_id"].tolist() == [
        "smi:local/orig2~2",  # smi:local/orig2 is row 3's own, valid identifier
        "smi:local/eu.emsc/unid",
        "smi:local/x.org/a__b(1,2)",
        "smi:local/orig2",
    ]
    # equal values, equal identifiers: references between objects stay consistent
    assert fixed["origin_id"].iloc[0] == fixed["resource_id"].iloc[0]
    assert fixed["origin_id"].iloc[2] == "smi:local/_"  # an empty path
    assert fixed["origin_id"].iloc[3] == "smi:ok.org/o/4" and pd.isna(fixed["origin_id"].iloc[1])
    assert fixed["resource_id_original"].tolist()[:3] == df["resource_id"].tolist()[:3]
    assert pd.isna(fixed["resource_id_original"].iloc[3])  # valid: not rewritten
    assert fixed.attrs["catalog_resource_id"] == "smi:local/cat"
    assert fixed.attrs["catalog_resource_id_original"] == "smi:cat"
    assert fixed.attrs["units"]["resource_id_original"] == ""
    path = write_quakeml(fixed, tmp_path / "a.xml")  # validated
    assert _validate(str(path)) is True
    cat = read_events(str(path))
    assert [str(e.resource_id) for e in cat] == fixed["resource_id"].tolist()
    assert cat[1].extra["resource_id_original"]["value"] == "smi://eu.emsc/unid"
    pd.testing.assert_frame_equal(read_quakeml(path), fixed, check_exact=True)
    # again: nothing left to do, the first originals stay
    again = rewrite_invalid_ids(fixed)
    assert again.attrs["rewritten_ids"] == 0
    pd.testing.assert_frame_equal(again, fixed, check_exact=True)
    assert rewrite_invalid_ids(df, authority="my.lab")["resource_id"].iloc[0] == "smi:my.lab/orig2"
    with pytest.raises(ValueError, match="authority='a/b' is not a QuakeML authority"):
        rewrite_invalid_ids(df, authority="a/b")


def test_the_way_out_that_the_refusal_names_is_importable_beside_the_writer(tmp_path):
    """``write_quakeml`` refuses invalid ids and names ``rewrite_invalid_ids()``: both it and
    the error are importable from ``labquake.catalog``, beside the writer, and work there."""
    import labquake.catalog as cat

    df = badly_named()
    with pytest.raises(cat.QuakeMLValidityError) as info:
        cat.write_quakeml(df, tmp_path / "a.xml")
    assert "rewrite_invalid_ids()" in str(info.value)
    path = cat.write_quakeml(cat.rewrite_invalid_ids(df), tmp_path / "a.xml")
    assert _validate(str(path)) is True
    assert {"QuakeMLValidityError", "rewrite_invalid_ids"} <= set(cat.__all__)
