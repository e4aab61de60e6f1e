"""Whole QuakeML round trips: a table read from another tool's file keeps the ObsPy tree.

``read_quakeml`` keeps the ObsPy catalogue beside the table (``attrs["obspy_catalog"]``) and
``write_quakeml`` writes the table into it.  Every QuakeML file of the installed ObsPy's test
data goes read_quakeml -> write_quakeml -> ``obspy.read_events`` and is compared, field by
field through the whole object tree, with ObsPy's reading of the original.  The only
differences allowed are those ``docs/families.md`` lists: labquake's ``lq:`` custom elements
(the table's columns on each event, the table's metadata on the catalogue) and its ``lq``
namespace prefix, and what ObsPy's own writer changes (:data:`OBSPY_OWN_CHANGES`).
"""

import copy
import io
import math
import warnings

import numpy as np
import pandas as pd
import pytest
from obspy import UTCDateTime, read_events
from obspy.core.event import Catalog, ResourceIdentifier
from obspy.core.util import AttribDict
from obspy.io.quakeml.core import _validate

from labquake.catalog import cluster_events
from labquake.catalog._quakeml_obspy import _map_ids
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
from labquake.data_schema import read_catalog, write_catalog

from ._obspy_quakeml import OBSPY, obspy_quakeml_files

QUAKEML_DATA = "io/quakeml/tests/data/"
KEPT = "obspy_catalog"
# ObsPy's deprecation warning when times of different precision are compared: an error
pytestmark = pytest.mark.filterwarnings(
    "error:Comparing UTCDateTime objects of different precision"
)


FILES = obspy_quakeml_files()

# What ObsPy's own round trip (read_events -> Catalog.write -> read_events) changes, by file:
# the path of the first difference and why.  labquake's file goes through ObsPy's writer
# too, so its reading is compared with ObsPy's own round trip, and that with the original.
OBSPY_OWN_CHANGES = {
    "core/tests/data/iris_events.xml": (
        "catalog.nsmap",
        "ObsPy declares the custom namespace on the root (ns0); the file declares it on "
        "the elements that use it",
    ),
    "io/quakeml/tests/data/iris_events.xml": ("catalog.nsmap", "as above"),
    "io/quakeml/tests/data/preferred.xml": ("catalog.nsmap", "as above"),
    "io/iaspei/tests/data/ipe202409sel_ims.xml": (
        "catalog.events[2].station_magnitudes[0].origin_id",
        "ObsPy writes the identifier 'None' as 'smi:local/None' (it prefixes smi:local/ to "
        "an identifier that is not a QuakeML one when that makes it one)",
    ),
}

# Files whose QuakeML the schema refuses, by file: what write_quakeml's refusal under
# validation says (QuakeMLValidityError's kind, else None for the schema's own refusal);
# they are then written with validate=False, unchecked, as ObsPy writes them.
REFUSED = {
    "core/tests/data/neries_events.xml": ("ids", "'smi://eu.emsc/unid', not a QuakeML resource"),
    "io/zmap/tests/data/neries_events.xml": ("ids", "'smi://eu.emsc/unid', not a QuakeML"),
    "io/quakeml/tests/data/invalid_id.xml": ("ids", r"RMHP\(60\)>>ITAPER.*not a QuakeML"),
    "io/quakeml/tests/data/preferred.xml": ("ids", "'smi:orig2', not a QuakeML resource"),
    "io/iaspei/tests/data/ipe202409sel_ims.xml": ("positions", "'latitude' is nan .* requires"),
    # two moment tensors with dataUsed alone: the RelaxNG wants their scalar moment, tensor...
    "io/quakeml/tests/data/quakeml_1.2_data_used.xml": (
        None,
        r"the event smi:ISC/evid=11713537 \(kept from the file read, no row\), its "
        r'<focalMechanism publicID="smi:ISC/fmid=292310"> fails the QuakeML 1.2 RelaxNG',
    ),
}


# ------------------------------------------------------------------ comparing ObsPy trees


def differences(a, b, path="catalog", out=None, limit=10) -> list[str]:
    """Where two ObsPy trees differ: ``"path: what"`` for each difference (up to ``limit``).

    Exact: the same type at every node, ResourceIdentifiers by their id, UTCDateTimes by
    their nanoseconds and precision, floats bit for bit (NaN equal to NaN), AttribDicts
    (every event type, QuantityError, extras) key by key, lists item by item, any other
    object by its ``__dict__``, the rest (str, int, bool, None) with ``==``.
    """
    out = [] if out is None else out
    if len(out) >= limit:
        return out
    if type(a) is not type(b):
        out.append(f"{path}: {type(a).__name__} {a!r} != {type(b).__name__} {b!r}")
    elif isinstance(a, ResourceIdentifier):
        if a.id != b.id:
            out.append(f"{path}: {a.id!r} != {b.id!r}")
    elif isinstance(a, UTCDateTime):
        if (a._ns, a.precision) != (b._ns, b.precision):
            out.append(f"{path}: {a} (precision {a.precision}) != {b} ({b.precision})")
    elif isinstance(a, float):
        if not (a == b and math.copysign(1, a) == math.copysign(1, b)) and not (
            math.isnan(a) and math.isnan(b)
        ):
            out.append(f"{path}: {a!r} != {b!r}")
    elif isinstance(a, list | tuple):
        if len(a) != len(b):
            out.append(f"{path}: {len(a)} items != {len(b)}")
        for k, (x, y) in enumerate(zip(a, b, strict=False)):
            differences(x, y, f"{path}[{k}]", out, limit)
    elif isinstance(a, AttribDict | dict):
        if list(a.keys()) != list(b.keys()):
            out.append(f"{path}: keys {list(a.keys())} != {list(b.keys())}")
        for key in a.keys():
            if key in b.keys():
                differences(a[key], b[key], f"{path}.{key}", out, limit)
    elif isinstance(a, Catalog) or (
        hasattr(a, "__dict__") and not isinstance(a, str | int | float | bool)
    ):
        differences(vars(a), vars(b), path, out, limit)
    elif a != b:
        out.append(f"{path}: {a!r} != {b!r}")
    return out


def first_difference(a, b) -> str | None:
    found = differences(a, b, limit=1)
    return found[0] if found else None


def without_labquake(catalog, prefix=True):
    """A copy without what labquake adds, and what it added: the ``lq:`` elements of the
    catalogue and of each event (``{"catalog": [...], event id: [...]}``, names in order)
    and (``prefix``: in a catalogue read from a file) the ``lq`` namespace prefix."""
    catalog = copy.deepcopy(catalog)
    added = {}
    for where, obj in [("catalog", catalog), *((str(e.resource_id), e) for e in catalog)]:
        extra = getattr(obj, "extra", None)
        if extra is None:
            continue
        names = [k for k, v in extra.items() if v.get("namespace") == NAMESPACE]
        added[where] = names
        rest = AttribDict({k: v for k, v in extra.items() if k not in names})
        if isinstance(obj, Catalog):
            obj.extra = rest
            if not rest:
                del obj.extra
        elif rest:
            obj.extra = rest
        else:
            del obj["extra"]
    if prefix:
        assert catalog.nsmap.pop("lq") == NAMESPACE
    return catalog, added


def read_quiet(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # ObsPy on the files' own flaws
        return read_events(path if isinstance(path, io.BytesIO) else str(path))


def obspy_round_trip(catalog):
    """ObsPy's own round trip: Catalog.write then read_events."""
    buf = io.BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # ObsPy on invalid identifiers
        catalog.write(buf, format="QUAKEML")
    buf.seek(0)
    return read_quiet(buf)


def read_table(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # events without origin, skipped
        return read_quakeml(path)


def write_table(table, path, validate=True):
    if validate:
        return write_quakeml(table, path)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # the counting warning
        return write_quakeml(table, path, validate=False)


def test_the_comparison_sees_every_kind_of_difference():
    ref = read_quiet(OBSPY / "io/seiscomp/tests/data/westaus_events.xml")  # picks, arrivals
    assert first_difference(ref, copy.deepcopy(ref)) is None
    origin = "catalog.events[0].origins[0]"
    changes = [
        (lambda c: setattr(c[0].origins[0].arrivals[1], "time_weight", 0.5),
         f"{origin}.arrivals[1].time_weight"),
        (lambda c: setattr(c[0].picks[2], "time", c[0].picks[2].time + 1e-6),
         "catalog.events[0].picks[2].time"),
        (lambda c: setattr(c[0].origins[0], "latitude", math.nextafter(c[0].origins[0].latitude,
                                                                        0.0)),
         f"{origin}.latitude"),
        (lambda c: setattr(c[0].origins[0].latitude_errors, "uncertainty", 0.125),
         f"{origin}.latitude_errors.uncertainty"),
        (lambda c: setattr(c[0].origins[0].quality, "used_phase_count", 3),
         f"{origin}.quality.used_phase_count"),
        (lambda c: setattr(c[0].origins[0].arrivals[0], "pick_id", ResourceIdentifier("smi:x/y")),
         f"{origin}.arrivals[0].pick_id"),
        (lambda c: c[0].picks.pop(), "catalog.events[0].picks"),
        (lambda c: setattr(c[0], "extra", {"a": {"value": "1", "namespace": "urn:x"}}),
         "catalog.events[0]: keys"),
        (lambda c: setattr(c[0].origins[0], "time", UTCDateTime(c[0].origins[0].time,
                                                                  precision=9)),
         f"{origin}.time"),
        (lambda c: setattr(c, "nsmap", {**c.nsmap, "x": "urn:x"}), "catalog.nsmap"),
    ]  # fmt: skip
    for change, where in changes:
        other = copy.deepcopy(ref)
        change(other)
        found = first_difference(ref, other)
        assert found is not None and found.startswith(where), (where, found)


# ------------------------------------------------------------------ every file, whole


def test_the_files_are_found_and_exercise_the_tree():
    assert sum(f.startswith(QUAKEML_DATA) for f in FILES) >= 16, FILES
    assert set(OBSPY_OWN_CHANGES) | set(REFUSED) <= set(FILES)
    kinds = {"picks": 0, "amplitudes": 0, "station_magnitudes": 0, "arrivals": 0,
             "comments": 0, "origins>1": 0, "magnitudes>1": 0, "focal_mechanisms": 0,
             "no origin": 0, "extra": 0}  # fmt: skip
    for name in FILES:
        for e in read_quiet(OBSPY / name):
            for key in ("picks", "amplitudes", "station_magnitudes", "comments",
                        "focal_mechanisms"):  # fmt: skip
                kinds[key] += len(getattr(e, key))
            kinds["arrivals"] += sum(len(o.arrivals) for o in e.origins)
            kinds["origins>1"] += len(e.origins) > 1
            kinds["magnitudes>1"] += len(e.magnitudes) > 1
            kinds["no origin"] += not e.origins
            kinds["extra"] += getattr(e, "extra", None) is not None or any(
                getattr(o, "extra", None) is not None for o in e.origins
            )
    assert all(kinds.values()), kinds


@pytest.mark.parametrize("name", FILES)
def test_obspy_file_round_trips_whole(tmp_path, name):
    path = OBSPY / name
    ref = read_quiet(path)
    own = obspy_round_trip(ref)
    changed = first_difference(ref, own)
    if name in OBSPY_OWN_CHANGES:
        assert changed is not None and changed.startswith(OBSPY_OWN_CHANGES[name][0]), changed
    else:
        assert changed is None

    table = read_table(path)
    assert isinstance(table.attrs[KEPT].catalog, Catalog)
    out = tmp_path / "back.xml"
    if name in REFUSED:
        kind, match = REFUSED[name]
        with pytest.raises(ValueError, match=match) as info:
            write_quakeml(table, out)
        assert getattr(info.value, "kind", None) == kind
        assert isinstance(info.value, QuakeMLValidityError) == (kind is not None)
        assert not out.exists()
        write_table(table, out, validate=False)
    else:
        write_table(table, out)
        assert _validate(str(out)) is True
    back, added = without_labquake(read_quiet(out))
    assert first_difference(own, back) is None
    # what labquake added: every column on each event of a row, its metadata on the catalogue
    columns = list(table.columns)
    rows = set(table["resource_id"])
    assert added.pop("catalog") == ["time_origin", "columns", "attrs", "layout"]
    assert added == {rid: columns for rid in rows}
    # origin times to the nanosecond, every origin (ObsPy alone rounds to the microsecond)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # ObsPy on the files' own flaws
        times = [o.time for e in read_quakeml_catalog(path) for o in e.origins]
        again = [o.time for e in read_quakeml_catalog(out) for o in e.origins]
    assert [t._ns for t in again] == [t._ns for t in times]
    # the file reads back as the same table, keeping the catalogue again, and writes the
    # same file again
    second = read_table(out)
    pd.testing.assert_frame_equal(second, table, check_exact=True)
    assert isinstance(second.attrs[KEPT], type(table.attrs[KEPT]))
    assert second.attrs.get("skipped_without_origin") == table.attrs.get("skipped_without_origin")
    write_table(second, tmp_path / "again.xml", validate=name not in REFUSED)
    assert (tmp_path / "again.xml").read_bytes() == out.read_bytes()


@pytest.mark.parametrize("name", [n for n in REFUSED if REFUSED[n][0] == "ids"])
def test_rewritten_ids_give_a_valid_file_that_keeps_every_original(tmp_path, name):
    table = read_table(OBSPY / name)
    fixed = rewrite_invalid_ids(table)
    assert fixed.attrs[KEPT] is not table.attrs[KEPT]  # a new handle, the old one unchanged
    assert first_difference(table.attrs[KEPT].catalog, read_quakeml_catalog(OBSPY / name)) is None
    out = write_quakeml(fixed, tmp_path / "fixed.xml")  # validated
    assert _validate(str(out)) is True
    # every identifier back to its original gives ObsPy's own round trip of the file
    original = dict(fixed.attrs.get("kept_ids_original", {}))
    for c in [c for c in fixed.columns if c.endswith("_original")]:
        for was, now in zip(fixed[c], fixed[c.removesuffix("_original")], strict=True):
            if not pd.isna(was):
                original[now] = was
    if "catalog_resource_id_original" in fixed.attrs:
        original[fixed.attrs["catalog_resource_id"]] = fixed.attrs["catalog_resource_id_original"]
    assert original
    back, _ = without_labquake(read_quiet(out))
    _map_ids(back, lambda v: original.get(v, v))
    assert first_difference(obspy_round_trip(read_quiet(OBSPY / name)), back) is None


# ------------------------------------------------------------------ the table wins


def written(table, tmp_path, name="out.xml"):
    """What ObsPy reads of ``write_quakeml(table)``, without labquake's additions."""
    return without_labquake(read_quiet(write_table(table, tmp_path / name)))


def test_dropping_a_row_drops_its_event(tmp_path):
    path = OBSPY / QUAKEML_DATA / "neries_events.xml"  # 3 events
    table = read_table(path)
    own = obspy_round_trip(read_quiet(path))
    back, _ = written(table.drop(index=1), tmp_path)
    assert [str(e.resource_id) for e in back] == [str(own[0].resource_id), str(own[2].resource_id)]
    del own.events[1]
    assert first_difference(own, back) is None
    # reordered rows: reordered events; no row at all: no event
    back, _ = written(table.iloc[::-1], tmp_path, "reversed.xml")
    assert [str(e.resource_id) for e in back] == table["resource_id"].tolist()[::-1]
    back, _ = written(table.iloc[:0], tmp_path, "none.xml")
    assert len(back) == 0 and str(back.resource_id) == str(own.resource_id)


def test_adding_families_adds_only_their_columns(tmp_path):
    path = OBSPY / QUAKEML_DATA / "neries_events.xml"
    table = read_table(path)
    table["x_hypo"] = table["longitude"] * 111195.0  # a position along a line [m]
    families = cluster_events(table, eta0=1e3)
    new = ["x_hypo", "family_id", "role", "parent_id", "nearest_id", "eta", "T", "R"]
    assert list(families.columns) == list(read_table(path).columns) + new
    assert families.attrs[KEPT] is table.attrs[KEPT]
    back, added = written(families, tmp_path)
    assert first_difference(obspy_round_trip(read_quiet(path)), back) is None
    assert added.pop("catalog") == ["time_origin", "columns", "attrs", "layout"]
    assert all(names[-len(new) :] == new for names in added.values()) and len(added) == 3
    # the columns come back from the file, with the catalogue kept again
    again = read_table(tmp_path / "out.xml")
    pd.testing.assert_frame_equal(again, families, check_exact=True)
    assert again.attrs["clustering"] == families.attrs["clustering"]
    assert KEPT in again.attrs


def changed_fields(table, tmp_path, path) -> list[str]:
    back, _ = written(table, tmp_path)
    return differences(obspy_round_trip(read_quiet(path)), back)


def test_changing_a_magnitude_changes_it_in_the_file(tmp_path):
    path = OBSPY / QUAKEML_DATA / "qml-example-1.2-RC3.xml"
    table = read_table(path)
    ref = read_quiet(path)
    k = [str(m.resource_id) for m in ref[0].magnitudes].index(table["magnitude_id"].iloc[0])
    where = f"catalog.events[0].magnitudes[{k}]"
    table.loc[0, "magnitude"] = 7.25
    assert changed_fields(table, tmp_path, path) == [f"{where}.mag: 3.662 != 7.25"]
    back, _ = written(table, tmp_path)
    assert back[0].magnitudes[k].mag_errors == ref[0].magnitudes[k].mag_errors  # kept
    table.loc[0, "magnitude_type"] = "Mw"
    assert changed_fields(table, tmp_path, path) == [
        f"{where}.mag: 3.662 != 7.25",
        f"{where}.magnitude_type: 'ML' != 'Mw'",
    ]


@pytest.mark.parametrize(
    ("column", "value", "fields"),
    [
        ("latitude", 12.5, ["origins[0].latitude"]),
        ("longitude", -7.0, ["origins[0].longitude"]),
        ("depth", 1234.5, ["origins[0].depth"]),
        # no depth: nor its uncertainty (QuakeML has none without a value)
        ("depth", np.nan, ["origins[0].depth", "origins[0].depth_errors"]),
        ("event_type", "explosion", ["event_type"]),
        ("moment", 2.5e17, ["focal_mechanisms[0].moment_tensor.scalar_moment"]),
        # no magnitude: the row's magnitude goes, and the preference that named it
        ("magnitude", np.nan, ["preferred_magnitude_id", "magnitudes"]),
    ],
)
def test_each_field_the_table_holds_is_written_where_it_changed(tmp_path, column, value, fields):
    name = {"moment": "io/ndk/tests/data/C200604092050A.xml",
            "magnitude": QUAKEML_DATA + "qml-example-1.2-RC3.xml"}.get(
        column, QUAKEML_DATA + "quakeml_1.2_origin.xml")  # fmt: skip
    path = OBSPY / name
    table = read_table(path)
    table.loc[0, column] = value
    found = changed_fields(table, tmp_path, path)
    assert [f.split(": ")[0] for f in found] == [f"catalog.events[0].{f}" for f in fields]


def test_a_changed_origin_time_is_written_to_the_nanosecond(tmp_path):
    path = OBSPY / QUAKEML_DATA / "quakeml_1.2_origin.xml"
    table = read_table(path)
    table["origin_time_ns"] += 1500  # 1.5 us later
    table["t_hypo"] += 1.5e-6
    found = changed_fields(table, tmp_path, path)
    assert len(found) == 1 and found[0].startswith("catalog.events[0].origins[0].time: "), found
    kept = read_quakeml_catalog(tmp_path / "out.xml")[0].origins[0].time
    assert kept._ns == table["origin_time_ns"].iloc[0]


def test_a_row_without_an_event_is_a_new_event_and_origin_less_events_stay(tmp_path):
    path = OBSPY / QUAKEML_DATA / "quakeml_1.2_pick.xml"  # one event, picks, no origin
    table = read_table(path)
    ids = [str(e.resource_id) for e in read_quiet(path)]
    assert len(table) == 0 and table.attrs["skipped_without_origin"] == ids
    back, _ = written(table, tmp_path)
    assert first_difference(obspy_round_trip(read_quiet(path)), back) is None
    # a listed event the table drops from the list: dropped from the file
    none = table.copy()
    none.attrs["skipped_without_origin"] = []
    assert len(written(none, tmp_path, "none.xml")[0]) == 0
    # a row added: a new event of the standard fields, after the kept one
    geo = read_table(OBSPY / QUAKEML_DATA / "quakeml_1.2_origin.xml")
    row = geo.drop(columns=["resource_id", "origin_id"]).assign(magnitude=2.5)
    row["t_hypo"] = row["origin_time_ns"] / 1e9  # the pick file's time_origin is 1970
    grown = pd.concat([table, row], ignore_index=True)
    grown.attrs = table.attrs
    back, added = written(grown, tmp_path, "grown.xml")
    assert len(back) == 2 and str(back[0].resource_id) == ids[0]
    new = back[1]
    assert str(new.resource_id).startswith("smi:labquake/")
    assert new.origins[0].latitude == geo["latitude"].iloc[0] and new.magnitudes[0].mag == 2.5
    assert added[str(new.resource_id)] == list(grown.columns)


def test_the_catalogue_is_kept_beside_the_table_through_pandas(tmp_path):
    path = OBSPY / QUAKEML_DATA / "iris_events.xml"
    table = read_table(path)
    handle = table.attrs[KEPT]
    derived = [table.copy(), table.assign(a=1.0), table.iloc[:1], table[["t_hypo"]],
               table.sort_values("t_hypo"), copy.deepcopy(table)]  # fmt: skip
    assert all(d.attrs[KEPT] is handle for d in derived)
    assert table["t_hypo"].attrs[KEPT] is handle  # a copied reference, not a copied tree
    # a CSV or Parquet file cannot hold it: a sentence that says so, and no error
    for fmt in ("csv", "parquet"):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            back = read_catalog(write_catalog(table, tmp_path / f"events.{fmt}"))
        assert back.attrs[KEPT] == str(handle) and "kept in memory" in back.attrs[KEPT]
        text = write_quakeml(back, tmp_path / f"{fmt}.xml").read_text()
        assert "<lq:layout>" not in text and "Flinn-Engdahl" not in text  # the table only
        assert "obspy_catalog" not in text


def test_to_obspy_and_from_obspy_keep_the_catalogue():
    path = OBSPY / QUAKEML_DATA / "usgs_event.xml"
    cat = read_quiet(path)
    table = from_obspy(cat)
    cat[0].origins[0].latitude = 0.0  # the caller's catalogue changes afterwards
    merged, added = without_labquake(to_obspy(table), prefix=False)
    reference = read_quiet(path)
    assert first_difference(reference, merged) is None
    assert added["catalog"][-1] == "layout"
    assert to_obspy(table) is not to_obspy(table)  # a new catalogue every time
    assert table.attrs[KEPT].catalog[0].origins[0].latitude == reference[0].origins[0].latitude


@pytest.mark.parametrize("validate", [True, False])
def test_the_file_is_obspys_document_of_to_obspy(tmp_path, validate):
    """write_quakeml shares the objects of unchanged events instead of copying them (ObsPy's
    deep copy costs more than its serializer): the same document as ObsPy's of to_obspy."""
    path = OBSPY / "io/seiscomp/tests/data/westaus_events.xml"
    table = read_table(path)
    table.loc[1, "depth"] += 250.0  # one event changed, one not
    table["family_id"] = np.array([0, 0])
    buf = io.BytesIO()
    to_obspy(table).write(buf, format="QUAKEML", nsmap={"lq": NAMESPACE})
    out = write_table(table, tmp_path / "out.xml", validate=validate)
    assert out.read_bytes() == buf.getvalue()
    kept = table.attrs[KEPT].catalog
    assert first_difference(kept, read_quakeml_catalog(path)) is None  # left as read
    assert "family_id" not in (getattr(kept[0], "extra", None) or {})


def test_what_cannot_be_written_into_the_kept_events_is_refused(tmp_path):
    table = read_table(OBSPY / QUAKEML_DATA / "usgs_event.xml")  # extra "eventid" (anss)
    with pytest.raises(
        ValueError,
        match=r"column 'eventid' at row 0: event .* has a custom "
        r"element 'eventid' in namespace 'http://anss.org/xmlns/catalog/0.1'",
    ):
        write_quakeml(table.assign(eventid=1), tmp_path / "a.xml")
    two = read_table(OBSPY / QUAKEML_DATA / "neries_events.xml")
    two.loc[1, "resource_id"] = two.loc[0, "resource_id"]
    with pytest.raises(ValueError, match="rows 0 and 1 have one resource identifier"):
        write_quakeml(two, tmp_path / "a.xml")
    assert list(tmp_path.iterdir()) == []


def test_a_labquake_catalogue_is_still_the_table_alone(tmp_path):
    table = pd.DataFrame(
        {"event_id": np.arange(3), "t_hypo": [0.5, 1.0, 2.0], "magnitude": [-7.0, np.nan, -6.5]}
    )
    path = write_quakeml(table, tmp_path / "lab.xml")
    assert "<lq:layout>" not in path.read_text()
    back = read_quakeml(path)
    assert KEPT not in back.attrs and KEPT not in from_obspy(read_quiet(path)).attrs
    pd.testing.assert_frame_equal(back, table, check_exact=True)
