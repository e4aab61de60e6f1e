"""Nothing silently wrong on the catalogue side: declared units, duplicated rows, events that
end before they start, a reversed slip sense, the estimates a reader must be told about, and
fits and figures that have nothing to say.

Each case is either handled correctly or refused in one line (exit status 2 from the command
line, a ``ValueError`` naming the field, the value and what was expected from the API),
before any work and without touching what is on disk.
"""

from __future__ import annotations

import json
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from labquake.catalog import catalogue_flags, catalogue_run, describe_flags, detect_events
from labquake.cli import main
from labquake.data_schema import (
    EVENT_COLUMNS,
    EXTRA_EVENT_COLUMNS,
    SchemaError,
    column_units,
    read_catalog,
    validate_catalog,
    write_catalog,
    write_run,
)
from labquake.data_schema.units import normalise_unit, to_schema_unit

from .conftest import fault_dataset, write_catalog_unchecked


def _events(n: int = 4) -> pd.DataFrame:
    """A valid catalogue of ``n`` distinct events (SI units)."""
    k = np.arange(n, dtype=np.float64)
    t_start = 1e-3 * (k + 1)
    moment = 10.0**k
    data = {
        "event_id": np.arange(n, dtype=np.int64),
        "t_start": t_start,
        "t_end": t_start + 5e-6,
        "duration": np.full(n, 5e-6),
        "t_hypo": t_start + 1e-6,
        "x_hypo": 1e-3 * (k + 1),
        "x_min": 1e-3 * (k + 1) - 1e-4,
        "x_max": 1e-3 * (k + 1) + 1e-4,
        "extent": np.full(n, 2e-4),
        "slip_mean": 1e-6 * (k + 1),
        "slip_max": 2e-6 * (k + 1),
        "peak_slip_rate": 1.0 + k,
        "moment": moment,
        "magnitude": (2.0 / 3.0) * (np.log10(moment) - 9.1),
        "stress_drop": 1e6 * (k + 1),
        "stress_drop_energy": 1e6 * (k + 1),
        "energy_radiated": 1e-3 * (k + 1),
        "energy_fracture": 1e-3 * (k + 1),
        "energy_dissipated": 1e-2 * (k + 1),
        "rupture_velocity": 2000.0 + k,
        "truncated": np.zeros(n, bool),
        "energy_heat": 1e-2 * (k + 1),
        "n_stations": np.full(n, 5, np.int64),
        "n_samples": np.full(n, 20, np.int64),
        "gap": np.zeros(n, bool),
        "rupture_velocity_unresolved": np.zeros(n, bool),
        "rupture_velocity_min": 1800.0 + k,
        "rupture_velocity_max": 2200.0 + k,
        "truncated_by": np.full(n, "none", dtype=object),
    }
    ev = pd.DataFrame(data)
    assert list(ev.columns) == [c.name for c in EVENT_COLUMNS + EXTRA_EVENT_COLUMNS]
    ev.attrs = {"units": column_units(ev.columns), "out_of_plane_width": 1.0}
    return ev


def _declare(path: Path, **units) -> Path:
    """Rewrite the ``# attrs:`` header of a CSV catalogue to declare ``units``."""
    lines = path.read_text(encoding="utf-8").splitlines(keepends=True)
    attrs = json.loads(lines[1][len("# attrs: ") :])
    attrs["units"].update(units)
    lines[1] = "# attrs: " + json.dumps(attrs) + "\n"
    path.write_text("".join(lines), encoding="utf-8")
    return path


def _one_line_error(capsys, command: str) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"labquake {command}: error: "), err
    return err


# ------------------------------------------------------------------- 1. declared units
def test_declared_units_are_converted_to_si_exactly_and_said(tmp_path):
    ev = _events()
    ev["moment"] = [1.0, 3.0, 10.0, 2.5e7]  # in dyn cm, as the file will declare
    ev["magnitude"] = (2.0 / 3.0) * (np.log10(1e-7 * ev["moment"]) - 9.1)  # (of N m)
    ev["t_hypo"] = ev["t_start"] * 1e3 + [1e-3, 5e-4, 2.5e-4, 1.25e-4]  # ms
    path = _declare(write_catalog_unchecked(ev, tmp_path / "cgs.csv"), moment="dyn·cm", t_hypo="ms")
    with pytest.warns(UserWarning, match=r"converted 'moment' from 'dyn·cm' to 'N m' \(x 1e-07"
                      r"\), 't_hypo' from 'ms' to 's' \(x 0\.001\)") as rec:  # fmt: skip
        back = read_catalog(path)
    assert len(rec) == 1 and rec[0].filename == __file__, [str(w.message) for w in rec]
    assert back["moment"][0] == 1e-7  # 1 dyn cm = 1e-7 N m, exactly
    assert back["moment"][3] == 2.5
    assert back["t_hypo"][0] == pytest.approx(1e-3 + 1e-6, rel=1e-15)
    one_ms = _declare(write_catalog_unchecked(ev.assign(t_hypo=1.0), tmp_path / "ms.csv"),
                      t_hypo="ms")  # fmt: skip
    with pytest.warns(UserWarning, match="'t_hypo' from 'ms'"):
        assert (read_catalog(one_ms)["t_hypo"] == 1e-3).all()  # 1 ms = 1e-3 s, exactly
    assert back.attrs["units"]["moment"] == "N m" and back.attrs["units"]["t_hypo"] == "s"
    assert back.attrs["units_converted"] == {"moment": "dyn·cm -> N m", "t_hypo": "ms -> s"}
    pd.testing.assert_series_equal(back["t_start"], ev["t_start"])  # undeclared: unchanged
    validate_catalog(back)
    # written back in SI and read again: nothing is converted twice
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = read_catalog(write_catalog(back, tmp_path / "si.csv"))
    pd.testing.assert_frame_equal(again, back, check_exact=True)


@pytest.mark.parametrize(("column", "unit", "value", "si"), [
    ("moment", "dyn*cm", 1.0, 1e-7), ("moment", "dyne-cm", 1.0, 1e-7),
    ("moment", "N·m", 2.0, 2.0), ("moment", "Nm", 2.0, 2.0),
    ("t_hypo", "us", 1.0, 1e-6), ("t_hypo", "µs", 1.0, 1e-6), ("t_hypo", "ns", 1.0, 1e-9),
    ("x_hypo", "mm", 1.0, 1e-3), ("x_hypo", "um", 1.0, 1e-6), ("x_hypo", "km", 1.0, 1e3),
    ("stress_drop", "MPa", 1.5, 1.5e6), ("stress_drop", "bar", 1.0, 1e5),
    ("stress_drop", "kPa", 1.0, 1e3), ("peak_slip_rate", "mm/s", 1.0, 1e-3),
    ("peak_slip_rate", "m s-1", 1.0, 1.0), ("energy_radiated", "erg", 1.0, 1e-7),
])  # fmt: skip
def test_each_spelling_of_a_known_unit_converts(tmp_path, column, unit, value, si):
    path = write_catalog(_events().assign(**{column: value}), tmp_path / "e.csv")
    _declare(path, **{column: unit})
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        back = read_catalog(path)
    assert (back[column] == si).all()
    assert back.attrs["units"][column] == column_units([column])[column]
    said = [str(w.message) for w in rec]
    assert said == ([] if si == value else [said[0]]) and all(unit in s for s in said)


@pytest.mark.parametrize(("column", "unit", "match"), [
    ("t_hypo", "m", r"column 't_hypo' is declared in 'm', a unit of length; expected a unit "
                    r"of time \(s, ms, us, ns\)"),
    ("moment", "J", r"column 'moment' is declared in 'J', a unit of energy; expected a unit "
                    r"of moment \(N m, dyn cm\)"),
    ("stress_drop", "psi", r"column 'stress_drop' is declared in the unknown unit 'psi'; "
                           r"expected a unit of stress \(Pa, kPa, MPa, GPa, bar\)"),
    ("magnitude", "Mw", r"column 'magnitude' is declared in 'Mw'; expected '1'"),
    ("truncated", "s", r"column 'truncated' is declared in 's'; expected '1'"),
])  # fmt: skip
def test_a_unit_of_another_quantity_or_unknown_is_refused(tmp_path, column, unit, match):
    path = _declare(write_catalog(_events(), tmp_path / "bad.csv"), **{column: unit})
    with pytest.raises(SchemaError, match=f"^bad.csv: {match}"):
        read_catalog(path)


def test_parquet_declared_units_are_converted_too(tmp_path):
    pytest.importorskip("pyarrow")
    ev = _events().assign(moment=1.0)
    ev.attrs["units"] = {**ev.attrs["units"], "moment": "dyn cm"}
    path = write_catalog(ev, tmp_path / "cgs.parquet")
    with pytest.warns(UserWarning, match="'moment' from 'dyn cm' to 'N m'"):
        assert (read_catalog(path)["moment"] == 1e-7).all()


def test_the_table_of_units_is_exact():
    assert normalise_unit(" dyne - cm ") == "dyn cm" and normalise_unit("μs") == "us"
    assert to_schema_unit("moment", "dyn·cm", "N m") * 10**7 == 1
    assert to_schema_unit("t_hypo", "ms", "s") * 1000 == 1
    assert to_schema_unit("t_hypo", "s", "s") == 1


def test_export_writes_si_quakeml_from_declared_units_and_refuses_a_wrong_one(tmp_path, capsys):
    from labquake.catalog import read_quakeml

    ev = _events().assign(moment=[1e7, 2e7, 3e7, 4e7])
    cgs = _declare(write_catalog_unchecked(ev, tmp_path / "cgs.csv"), moment="dyne-cm")
    assert main(["export", str(cgs), "--format", "quakeml", "-o", str(tmp_path / "a.xml")]) == 0
    out = capsys.readouterr()
    assert "labquake export: warning: read_catalog: cgs.csv: converted 'moment' from " in out.err
    np.testing.assert_array_equal(read_quakeml(tmp_path / "a.xml")["moment"], [1, 2, 3, 4])
    # a time in metres: refused, the earlier output untouched and nothing else written
    bad = _declare(write_catalog(_events(), tmp_path / "bad.csv"), t_hypo="m")
    before = (tmp_path / "a.xml").read_bytes()
    files = sorted(tmp_path.iterdir())
    assert main(["export", str(bad), "--format", "quakeml", "-o", str(tmp_path / "a.xml"),
                 "--overwrite"]) == 2  # fmt: skip
    err = _one_line_error(capsys, "export")
    assert "column 't_hypo' is declared in 'm', a unit of length; expected a unit of time" in err
    assert (tmp_path / "a.xml").read_bytes() == before and sorted(tmp_path.iterdir()) == files


def _in_lab_units(ev: pd.DataFrame) -> pd.DataFrame:
    """``ev`` with its times in µs, positions in mm and moments in dyn cm, honestly
    declared in its ``attrs["units"]``."""
    lab = ev.copy()
    lab.attrs = {**ev.attrs, "units": dict(ev.attrs["units"])}
    for column, unit, factor in (("t_start", "us", 1e6), ("t_end", "us", 1e6),
                                 ("duration", "us", 1e6), ("t_hypo", "us", 1e6),
                                 ("x_hypo", "mm", 1e3), ("x_min", "mm", 1e3),
                                 ("x_max", "mm", 1e3), ("extent", "mm", 1e3),
                                 ("moment", "dyn cm", 1e7)):  # fmt: skip
        lab[column] = lab[column] * factor
        lab.attrs["units"][column] = unit
    return lab


def test_the_quakeml_writers_convert_a_table_s_declared_units(tmp_path):
    """A table in µs, mm and dyn cm that says so: to_obspy and write_quakeml write the SI
    document of the SI table (origin times 1e6 too late and moments 1e7 too large before),
    say so once, and leave the caller's table as it was."""
    from obspy import read_events

    from labquake.catalog import read_quakeml, to_obspy, write_quakeml

    si, lab = _events(), _in_lab_units(_events())
    before = lab.copy()
    with pytest.warns(UserWarning, match=r"^to_obspy: converted 't_start' from 'us' to 's' "
                                         r"\(x 1e-06\).* as its attrs\['units'\] declares") as rec:
        cat = to_obspy(lab)
    assert len(rec) == 1 and rec[0].filename == __file__
    ref = to_obspy(si)
    for a, b in zip(cat, ref, strict=True):
        assert a.preferred_origin().time == b.preferred_origin().time
        moment = a.focal_mechanisms[0].moment_tensor.scalar_moment
        assert moment == pytest.approx(b.focal_mechanisms[0].moment_tensor.scalar_moment,
                                       rel=1e-15)  # fmt: skip
    with pytest.warns(UserWarning, match="^write_quakeml: converted 't_start'"):
        write_quakeml(lab, tmp_path / "lab.xml")
    back = read_quakeml(tmp_path / "lab.xml")
    np.testing.assert_allclose(back["t_hypo"], si["t_hypo"], rtol=1e-15)
    np.testing.assert_allclose(back["moment"], si["moment"], rtol=1e-15)
    assert back.attrs["units"]["t_hypo"] == "s" and back.attrs["units"]["moment"] == "N m"
    first = read_events(str(tmp_path / "lab.xml"))[0].preferred_origin().time
    assert abs(first - ref[0].preferred_origin().time) < 1e-9
    pd.testing.assert_frame_equal(lab, before)  # (the caller's table: not converted in place)
    assert lab.attrs["units"]["t_hypo"] == "us"
    # a time declared in metres: refused, naming the writer and the column
    lab.attrs["units"]["t_hypo"] = "m"
    with pytest.raises(SchemaError, match=r"^write_quakeml: column 't_hypo' is declared in "
                                          r"'m', a unit of length"):  # fmt: skip
        write_quakeml(lab, tmp_path / "bad.xml")
    assert not (tmp_path / "bad.xml").exists()


def test_cluster_events_converts_declared_units_and_refuses_duplicated_ids():
    """The library's clustering as the command's: times in µs and positions in mm, declared,
    give the SI families and η (η0 was 1e9 too large before), and two concatenated
    catalogues, whose ids name two rows each, are refused."""
    from labquake.catalog import cluster_events

    si = _events(6)
    si["t_hypo"] = si["t_start"] = np.array([0.0, 1e-4, 1.5e-4, 5e-3, 5.1e-3, 9e-3])
    si["t_end"] = si["t_start"] + 5e-6
    si["t_hypo"] = si["t_start"] + 1e-6
    ref = cluster_events(si, eta0=1e-2)
    with pytest.warns(UserWarning, match=r"^cluster_events: converted 't_start' from 'us'"):
        got = cluster_events(_in_lab_units(si), eta0=1e-2)
    for column in ("parent_id", "family_id", "eta", "T", "R"):
        np.testing.assert_allclose(got[column].to_numpy(float), ref[column].to_numpy(float),
                                   rtol=1e-12, err_msg=column)  # fmt: skip
    assert list(got["role"]) == list(ref["role"]) and ref["role"].nunique() > 1
    assert got.attrs["units"]["t_hypo"] == "s" and got["t_hypo"].max() < 1e-2
    both = pd.concat([si, si], ignore_index=True)
    both.attrs = si.attrs
    with pytest.raises(SchemaError, match=r"^cluster_events: column 'event_id': event_id 0 "
                                          r"appears 2 times"):  # fmt: skip
        cluster_events(both, eta0=1e-2)


@pytest.mark.parametrize("status, why", [
    ("running", r"a run still being written, or one whose writer was killed"),
    ("stopped", r"a run stopped to be resumed: `labquake simulate --resume RUN` continues it"),
    ("failed: non-finite grain velocity at step 1234", r"a run that failed; the events near"),
])  # fmt: skip
def test_a_catalogue_of_an_unfinished_run_says_so(tmp_path, status, why):
    """A run file's status other than complete (a killed writer leaves "running"): the
    catalogue is of the record so far, which detect_events warns of and records in
    attrs["run_status"], so that the files written from it carry it."""
    v = np.zeros((60, 8))
    v[20:26, 2:6] = 1.0
    path = tmp_path / "run.nc"
    write_run(fault_dataset(v, status=status), path)
    match = (rf"^the run file's status is {re.escape(repr(status))} \({why}.*\): the "
             r"catalogue covers its record up to t = 5\.9e-06 s only")  # fmt: skip
    with pytest.warns(UserWarning, match=match) as rec:
        ev = detect_events(path, threshold=0.1)
    assert len(rec) == 1 and rec[0].filename == __file__
    assert len(ev) == 1 and ev.attrs["run_status"] == status
    back = read_catalog(write_catalog(ev, tmp_path / "events.csv"))
    assert back.attrs["run_status"] == status
    with warnings.catch_warnings():  # a complete run, or one with no status: no warning
        warnings.simplefilter("error")
        write_run(fault_dataset(v, status="complete"), tmp_path / "c.nc")
        write_run(fault_dataset(v), tmp_path / "p.nc")
        done = detect_events(tmp_path / "c.nc", threshold=0.1)
        plain = detect_events(tmp_path / "p.nc", threshold=0.1)
    assert done.attrs["run_status"] == "complete" and "run_status" not in plain.attrs


def test_standard_fields_edited_by_another_tool_are_said_to_disagree_with_the_lq_values(
    tmp_path,
):
    """A colleague revises an event in ObsPy (its magnitude, its origin time by 1 ms, its
    moment) and writes the file again: ObsPy keeps the lq: elements as they were, which
    the readers take, so both say the two disagree, naming the first event and each field.
    ObsPy's own rewrite of an unedited file (its origin times to the microsecond) is not a
    disagreement."""
    from labquake.catalog import from_obspy, read_quakeml, to_obspy

    ev = _events()
    cat = to_obspy(ev)
    cat.write(str(tmp_path / "same.xml"), format="QUAKEML")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        from_obspy(cat)
        read_quakeml(tmp_path / "same.xml")
    cat[1].magnitudes[0].mag = -3.0
    cat[1].origins[0].time = cat[1].origins[0].time + 1e-3
    cat[1].focal_mechanisms[0].moment_tensor.scalar_moment = 1e5
    cat.write(str(tmp_path / "edited.xml"), format="QUAKEML")
    match = (r"1 event\(s\) whose standard QuakeML fields disagree with their lq: values.*"
             r"the first, event_id 1: origin time \+0\.001 s from its t_hypo; magnitude -3\.0, "
             r"not -5\.(4|39)\d*; scalar moment 100000\.0 N m, not 10\.0")  # fmt: skip
    for who, read in (("from_obspy", lambda: from_obspy(cat)),
                      ("read_quakeml", lambda: read_quakeml(tmp_path / "edited.xml"))):  # fmt: skip
        with pytest.warns(UserWarning, match=f"^{who}: " + match) as rec:
            back = read()
        assert len(rec) == 1 and rec[0].filename == __file__
        assert back["moment"][1] == 10.0  # (the lq: values, as written)


def test_the_statistics_of_a_table_convert_its_declared_units():
    """scaling_relations' prefactors and sequence_times' times [s] are those of the SI
    table when the table is in µs, mm and dyn cm and says so (1e6 too large before)."""
    from labquake.stats import scaling_relations, sequence_times

    si = _events(6)
    si["moment"] = 10.0 ** np.array([1.0, 1.5, 2.0, 2.5, 3.0, 3.5])
    si["magnitude"] = (2.0 / 3.0) * (np.log10(si["moment"]) - 9.1)
    si["duration"] = 1e-6 * (si["moment"] / 10.0) ** (1 / 3)
    si["t_end"] = si["t_start"] + si["duration"]
    si["t_hypo"] = si["t_start"] + 0.5 * si["duration"]
    lab = _in_lab_units(si)
    ref = scaling_relations(si)
    with pytest.warns(UserWarning, match="^scaling_relations: converted"):
        got = scaling_relations(lab)
    assert set(got) == set(ref) and len(ref) > 0
    for name in ref:
        assert got[name].prefactor == pytest.approx(ref[name].prefactor, rel=1e-9), name
        assert got[name].exponent == pytest.approx(ref[name].exponent, rel=1e-9), name
    families = {"family_id": np.zeros(6, np.int64),
                "role": ["mainshock", *["aftershock"] * 5],
                "parent_id": np.array([-1, 0, 0, 0, 0, 0], np.int64)}  # fmt: skip
    si, lab = si.assign(**families), lab.assign(**families)
    with pytest.warns(UserWarning, match="^sequence_times: converted"):
        times = sequence_times(lab)
    np.testing.assert_allclose(times, sequence_times(si), rtol=1e-12)
    assert times.max() < 1e-2  # seconds


def test_a_history_group_that_breaks_the_schema_is_an_error_not_a_missing_history(
    tmp_path, capsys
):
    """A history whose sigma1 is in MPa was taken for no history at all: the loading
    stage's start was lost, and a slip of the confinement was catalogued as an earthquake.
    The error reaches the caller and `labquake detect`; a file without a history group is
    catalogued as before."""
    v = np.zeros((60, 12))
    v[20:26, 3:9] = 2.0
    root = fault_dataset(v)
    t = root["time"].values
    history = xr.Dataset(
        {"stage": ("time", (t >= 4e-6).astype(float), {"units": "1", "long_name": "stage"}),
         "sigma1": ("time", np.full(t.size, 100.0), {"units": "MPa", "long_name": "s1"})},
        coords={"time": ("time", t, {"units": "s", "long_name": "time"})},
    )  # fmt: skip
    path = tmp_path / "run.nc"
    write_run(root, path, groups={"history": history}, validate=False)
    with pytest.raises(SchemaError, match=r"variable 'sigma1' has units 'MPa'"):
        catalogue_run(path)
    assert main(["detect", str(path), "-o", str(tmp_path / "events.csv")]) == 2
    assert "variable 'sigma1' has units 'MPa'" in _one_line_error(capsys, "detect")
    plain = tmp_path / "plain.nc"
    write_run(root, plain)
    assert len(catalogue_run(plain, threshold=0.5)) == 1


# ------------------------------------------------------------------- 2. duplicated rows
def _concatenated(renumber: bool) -> pd.DataFrame:
    ev = _events(3)
    both = pd.concat([ev, ev], ignore_index=True).sort_values("t_start", kind="stable")
    both = both.reset_index(drop=True)
    if renumber:
        both["event_id"] = np.arange(len(both))
    both.attrs = ev.attrs
    return both


def test_duplicated_event_ids_are_refused_naming_the_first_and_the_count(tmp_path):
    both = _concatenated(renumber=False)
    match = (r"column 'event_id': event_id 0 appears 2 times \(rows \[0, 1\]\); 3 ids are "
             r"duplicated; expected one row per event_id")  # fmt: skip
    with pytest.raises(SchemaError, match=match):
        validate_catalog(both)
    path = write_catalog_unchecked(both, tmp_path / "twice.csv")
    with pytest.raises(SchemaError, match="^twice.csv: " + match):
        read_catalog(path)


def test_repeated_events_under_other_ids_are_warned_about(tmp_path):
    both = _concatenated(renumber=True)
    match = (r"3 event\(s\) repeat an earlier one exactly \(the same t_start, t_end, t_hypo, "
             r"x_hypo, x_min, x_max, magnitude, moment\), the first event_id 1 repeating "
             r"event_id 0")  # fmt: skip
    with pytest.warns(UserWarning, match="validate_catalog: " + match):
        validate_catalog(both)
    path = write_catalog(both, tmp_path / "twice.csv")
    with pytest.warns(UserWarning, match="read_catalog: twice.csv: " + match) as rec:
        back = read_catalog(path)
    assert len(rec) == 1 and rec[0].filename == __file__ and len(back) == 6
    with warnings.catch_warnings():  # distinct events: no warning
        warnings.simplefilter("error")
        validate_catalog(_events())
        read_catalog(write_catalog(_events(), tmp_path / "once.csv"))


def test_cluster_refuses_duplicated_ids_and_warns_of_repeated_events(tmp_path, capsys):
    ids = write_catalog_unchecked(_concatenated(renumber=False), tmp_path / "ids.csv")
    out = tmp_path / "families.csv"
    assert main(["cluster", str(ids), "-o", str(out), "--eta0", "1"]) == 2
    assert "event_id 0 appears 2 times (rows [0, 1])" in _one_line_error(capsys, "cluster")
    assert not out.exists() and not out.with_name(out.name + ".partial").exists()
    copies = write_catalog(_concatenated(renumber=True), tmp_path / "copies.csv")
    assert main(["cluster", str(copies), "-o", str(out), "--eta0", "1"]) == 0
    said = capsys.readouterr()
    assert said.err.startswith("labquake cluster: warning: read_catalog: copies.csv: 3 event(s) "
                               "repeat an earlier one exactly")  # fmt: skip
    assert said.err.count("\n") == 1 and said.out.startswith("6 events")


# -------------------------------------------------------- 3. an end before the start
def test_an_event_that_ends_before_it_starts_is_refused(tmp_path, capsys):
    ev = _events()
    ev.loc[2, "t_end"] = ev.loc[2, "t_start"] - 1e-6
    match = (r"event_id 2: 't_end' = 0\.002999 s precedes 't_start' = 0\.003 s; expected "
             r"t_end >= t_start")  # fmt: skip
    with pytest.raises(SchemaError, match=match):
        validate_catalog(ev)
    path = write_catalog_unchecked(ev, tmp_path / "backwards.csv")
    with pytest.raises(SchemaError, match="^backwards.csv: " + match):
        read_catalog(path)
    for argv in (
        ["cluster", str(path), "--eta0", "1", "-o", str(tmp_path / "f.csv")],
        ["export", str(path), "--format", "quakeml", "-o", str(tmp_path / "e.xml")],
        ["export", str(path), "--format", "csv", "-o", str(tmp_path / "e.csv")],
    ):
        before = sorted(tmp_path.iterdir())
        assert main(argv) == 2
        assert "event_id 2: 't_end' = 0.002999 s precedes" in _one_line_error(capsys, argv[0])
        assert sorted(tmp_path.iterdir()) == before


def test_the_commands_check_quakeml_input_the_same_way(tmp_path, capsys):
    from labquake.catalog import write_quakeml

    ev = _events()
    ev.loc[1, "t_end"] = ev.loc[1, "t_start"] - 1e-6  # QuakeML itself does not mind
    bad = write_quakeml(ev, tmp_path / "backwards.xml")
    out = tmp_path / "families.csv"
    assert main(["cluster", str(bad), "--eta0", "1", "-o", str(out)]) == 2
    assert "backwards.xml: event_id 1: 't_end' = 0.001999 s precedes 't_start' = 0.002 s" in (
        _one_line_error(capsys, "cluster")
    )
    assert not out.exists()
    copies = write_quakeml(_concatenated(renumber=True), tmp_path / "copies.xml")
    assert main(["export", str(copies), "--format", "csv", "-o", str(tmp_path / "c.csv")]) == 0
    err = capsys.readouterr().err
    assert err.startswith("labquake export: warning: copies.xml: 3 event(s) repeat an earlier")


# ------------------------------------------------------------ 4. a reversed slip sense
def _one_rupture(sign: float = 1.0):
    v = np.zeros((60, 12))
    v[20:26, 3:9] = 2.0
    return fault_dataset(sign * v)


def test_a_slip_rate_of_the_opposite_sign_is_warned_about(tmp_path):
    with pytest.warns(UserWarning, match=r"'slip_rate' is below -threshold = -0\.5 m/s at 36 "
                      r"samples, more than the 0 samples of the 0 event\(s\)") as rec:  # fmt: skip
        events = detect_events(_one_rupture(-1.0), 0.5)
    assert len(events) == 0 and rec[0].filename == __file__
    assert "negate slip_rate" in str(rec[0].message)
    path = tmp_path / "reversed.nc"
    write_run(_one_rupture(-1.0), path)
    with pytest.warns(UserWarning, match="at 36 samples, more than the 0 samples"):
        detect_events(path, 0.5, block_rows=7)  # chunked: counted block by block
    with warnings.catch_warnings():  # the convention's sign, with a little back-slip: none
        warnings.simplefilter("error")
        ds = _one_rupture()
        ds["slip_rate"].values[27, 3:9] = -1.0
        assert len(detect_events(ds, 0.5)) == 1


def test_ringing_as_fast_both_ways_is_not_taken_for_a_reversed_record():
    """A record whose slip rate rings through the threshold both ways, backwards at more
    samples than its one event holds but no faster than it slips forwards (the demo's
    loading system after a start): the convention is not questioned."""
    ds = _one_rupture()
    v = ds["slip_rate"].values
    v[20:26, 3:9] = 0.0
    v[10, 4:6] = 0.7  # one short event forwards ...
    v[40:44, 2:8] = -0.6  # ... and ringing backwards at 24 samples, slower than it
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert len(detect_events(ds, 0.5)) == 1
    v[40:44, 2:8] = -1.2  # backwards faster by more than the factor: warned
    with pytest.warns(UserWarning, match="reaches 1.2 m/s backwards against 0.7 m/s forwards"):
        detect_events(ds, 0.5)


def test_detect_command_says_how_much_of_the_record_has_no_data(tmp_path, capsys):
    """A run whose stations lost data for longer than max_gap: those samples are never
    searched (an event inside them is not there), and the summary line says how many."""
    ds = _one_rupture()
    ds["slip_rate"].values[40:46, 2:5] = np.nan  # 6 samples at 3 stations
    write_run(ds, tmp_path / "holed.nc")
    assert main(["detect", str(tmp_path / "holed.nc"), "--threshold", "0.5", "-o",
                 str(tmp_path / "ev.csv")]) == 0  # fmt: skip
    out = capsys.readouterr().out
    assert out.startswith(f"1 events -> {tmp_path / 'ev.csv'}; ")
    assert "18 station-samples without data (NaN runs longer than max_gap = 1 samples) were " \
        "not searched" in out


def test_detect_command_warns_of_a_reversed_slip_sense(tmp_path, capsys):
    write_run(_one_rupture(-1.0), tmp_path / "reversed.nc")
    with pytest.warns(UserWarning, match="slips against the convention"):
        assert main(["detect", str(tmp_path / "reversed.nc"), "--threshold", "0.5", "-o",
                     str(tmp_path / "ev.csv")]) == 0  # fmt: skip
    assert capsys.readouterr().out == f"0 events -> {tmp_path / 'ev.csv'}\n"


# ------------------------------------------------------- 5. estimates to be told about
def _flagged_run():
    """One event at the fault's first station (truncated) in a stress that rises over it
    and is negative throughout (a negative E_D)."""
    v = np.zeros((60, 12))
    v[20:26, 0:5] = 2.0
    tau = np.full(v.shape, -1e6)
    tau[26:] = -0.5e6
    return fault_dataset(v, tau=tau)


def test_flags_count_negative_estimates_stress_increases_and_truncation():
    events = detect_events(_flagged_run(), 0.5)
    assert len(events) == 1 and events["truncated"][0]
    assert events["stress_drop"][0] < 0 and events["energy_dissipated"][0] < 0
    assert events["energy_radiated"][0] > 0
    flags = catalogue_flags(events)
    assert flags == {"n_events": 1, "negative_energy": 1,
                     "negative": {"E_R": 0, "E_G": 0, "E_D": 1}, "stress_increase": 1,
                     "truncated": 1, "largest_truncated": True,
                     "truncated_by": {"first station": 1}, "before_loading": 0,
                     "out_of_plane_width": 0.01}  # fmt: skip
    assert describe_flags(events) == (
        "flagged: 1 with a negative energy estimate (E_D < 0: 1), 1 with a stress increase "
        "(stress_drop < 0), 1 truncated (the largest too; by first station 1); Mw for "
        "out_of_plane_width = 0.01 m"
    )
    assert describe_flags(_events()) == "flagged: none; Mw for out_of_plane_width = 1 m"
    assert describe_flags(_events().iloc[:0]) == ""
    assert "out_of_plane_width = 0.01 m" in events.attrs["magnitude_basis"]


def test_detect_summary_line_names_the_flags_and_the_width(tmp_path, capsys):
    write_run(_flagged_run(), tmp_path / "run.nc")
    out = tmp_path / "ev.csv"
    assert main(["detect", str(tmp_path / "run.nc"), "--threshold", "0.5", "-o", str(out)]) == 0
    assert capsys.readouterr().out == (
        f"1 events -> {out}; flagged: 1 with a negative energy estimate (E_D < 0: 1), 1 with "
        "a stress increase (stress_drop < 0), 1 truncated (the largest too; by first station "
        "1); Mw for out_of_plane_width = 0.01 m\n"
    )


def _staged(tmp_path):
    """A run with one rupture in the isotropic stage (before 4 us) and one after."""
    v = np.zeros((100, 12))
    v[10:14, 3:9] = 2.0
    v[60:64, 3:9] = 2.0
    ds = fault_dataset(v)
    th = np.arange(0, 100e-7, 1e-7)
    history = xr.Dataset(
        {"stage": ("time", (th >= 4e-6).astype(float), {"units": "1", "long_name": "stage"})},
        coords={"time": ("time", th, {"units": "s", "long_name": "time"})},
    )
    write_run(ds, tmp_path / "staged.nc", groups={"history": history})
    return ds, history


def test_events_before_the_loading_stage_are_left_out_or_flagged(tmp_path, capsys):
    ds, history = _staged(tmp_path)
    kept = catalogue_run(ds, history, threshold=0.5, cluster=False)
    assert len(kept) == 1 and kept["t_start"][0] >= 4e-6  # the catalogue step leaves it out
    everything = detect_events(ds, 0.5)  # every sample: the isotropic stage's event too
    assert len(everything) == 2
    assert "1 before the loading stage (t < 4e-06 s)" in describe_flags(everything, 4e-6)
    out = tmp_path / "ev.csv"
    assert main(["detect", str(tmp_path / "staged.nc"), "--threshold", "0.5", "-o",
                 str(out)]) == 0  # fmt: skip
    assert "2 events -> " in (line := capsys.readouterr().out)
    assert "1 before the loading stage (t < 4e-06 s)" in line


def test_a_b_value_of_fewer_than_ten_events_warns():
    from labquake.stats import b_value, mc_b_stability, mc_maxc

    mags = np.round(np.array([1.0, 1.1, 1.1, 1.2, 1.4, 1.5, 1.9, 2.3]), 1)
    with pytest.warns(UserWarning, match=r"b_value: b = .* from n = 8 magnitudes, fewer than "
                      r"10") as rec:  # fmt: skip
        b_value(mags, 1.0, 0.1)
    assert rec[0].filename == __file__
    many = np.round(np.concatenate([mags, [1.0, 1.3, 1.6]]), 1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        b_value(many, 1.0, 0.1)  # 11 events
        b_value(mags, 1.0, 0.1, warn_below=0)
        mc_maxc(mags, 0.1)
        mc_b_stability(many, 0.1)  # its scan goes below 10 events above high Mc: silent


def test_demo_summary_says_the_flags_and_why_there_is_no_b_value(tmp_path):
    from labquake.pipeline import DemoSummary, format_demo_summary
    from labquake.stats import catalogue_b_value

    events = detect_events(_flagged_run(), 0.5)
    events.attrs["detection_start"] = 0.0
    path = write_catalog(events, tmp_path / "events.csv")
    headline = catalogue_b_value(events["magnitude"])
    summary = DemoSummary(
        run_file=tmp_path / "run.nc", catalogue=path, quakeml=tmp_path / "events.xml",
        figures=[], scene={"width": 2e-3, "height": 4e-3, "grain_size": 5e-5,
                           "sigma3": 4.5e7, "plate_velocity": 0.5},
        threshold=0.5, n_events=1, n_families=0, magnitude_range=(-6.0, -6.0),
        detection_rule="given", stick_slip={}, b=headline.b, b_std=headline.std,
        mc=headline.mc, first_peak=0.36, first_peak_strain=0.006, stick_slip_range=(0.28, 0.4),
        damage_thickness=7e-5, broken_fraction=0.18, final_strain=0.016, simulated=1.45e-4,
        seconds={}, b_reason=headline.reason,
    )  # fmt: skip
    lines = format_demo_summary(summary).splitlines()
    assert ("flagged    1 with a negative energy estimate (E_D < 0: 1), 1 with a stress "
            "increase (stress_drop < 0), 1 truncated (the largest too; by first station 1); "
            "Mw for out_of_plane_width = 0.01 m") in lines  # fmt: skip
    assert "b-value    none: 1 events; a b-value needs at least 10" in lines


# ------------------------------------------------------------------ 6. fits and figures
def _c_at_zero():
    """Times whose likelihood rises all the way to c = 0, with a covariance whose c
    variance comes out negative (found by a search over random samples)."""
    rng = np.random.default_rng(6)
    n = int(rng.integers(10, 40))
    return np.sort(rng.uniform(0, 1, n) ** rng.uniform(0.5, 4)), 0.001, 1.0


def test_omori_fit_at_a_bound_or_without_a_covariance_is_not_converged():
    from labquake.stats import omori_fit, simulate_omori

    t, S, T = _c_at_zero()
    fit = omori_fit(t, S, T)
    assert fit.c_at_boundary and np.diag(fit.cov)[1] < 0  # what used to pass as converged
    assert not fit.converged
    assert "is at its lower bound 0" in fit.reason
    assert "the covariance is not positive definite" in fit.reason
    assert "c_err not finite" in fit.reason
    degenerate = omori_fit(np.full(20, 0.5), 0.0, 1.0)
    assert not degenerate.converged and "lower bound" in degenerate.reason
    good = omori_fit(simulate_omori(50.0, 0.01, 1.1, 0.0, 100.0, seed=3), 0.0, 100.0)
    assert good.converged and good.reason == "" and np.all(np.linalg.eigvalsh(good.cov) > 0)


def test_omori_figure_says_the_fit_did_not_converge_instead_of_drawing_it():
    from labquake.stats import omori_fit, plots, simulate_omori

    t, S, T = _c_at_zero()
    fig = plots.plot_omori(t, S, T)
    ax = fig.axes[0]
    assert not [ln for ln in ax.get_lines() if ln.get_label().startswith("K=")]
    texts = [x.get_text() for x in ax.texts]
    assert any(x.startswith("Omori–Utsu fit did not converge:") for x in texts), texts
    assert "fit did not converge" in ax.get_title()
    times = simulate_omori(50.0, 0.01, 1.1, 0.0, 100.0, seed=3)
    good = omori_fit(times, 0.0, 100.0)
    assert good.converged
    drawn = plots.plot_omori(times, 0.0, 100.0, fit=good).axes[0]
    assert [ln for ln in drawn.get_lines() if ln.get_label().startswith("K=")]
    assert not drawn.texts


def test_no_scaling_figure_for_an_empty_catalogue(tmp_path, capsys):
    from labquake.stats import plots

    empty = _events().iloc[:0]
    with pytest.raises(ValueError, match="no scaling relation to draw: the catalogue has 0 "
                       "events"):  # fmt: skip
        plots.plot_scaling(empty)
    truncated = _events().assign(truncated=True)
    with pytest.raises(ValueError, match="has 4 events, 0 not truncated"):
        plots.plot_scaling(truncated)
    path = write_catalog(empty, tmp_path / "empty.csv")
    assert main(["plot", str(path), "-o", str(tmp_path / "figs")]) == 0
    out = capsys.readouterr().out
    assert "skipped scaling: no scaling relation to draw: the catalogue has 0 events" in out
    assert not list((tmp_path / "figs").glob("*.png"))
    assert math.isfinite(plots.plot_scaling(_events(6)).axes[0].get_xlim()[0])


# ------------------------------------------------------------ 7. nothing replaced unasked
def test_the_catalogue_commands_replace_an_output_only_when_asked(tmp_path, capsys):
    """detect, cluster and export refuse an existing output (naming it and --overwrite),
    change nothing on disk, and replace it with --overwrite."""
    write_run(_one_rupture(), tmp_path / "run.nc")
    ev = tmp_path / "ev.csv"
    assert main(["detect", str(tmp_path / "run.nc"), "--threshold", "0.5", "-o", str(ev)]) == 0
    fam = tmp_path / "fam.csv"
    assert main(["cluster", str(ev), "-o", str(fam), "--eta0", "1e-3"]) == 0
    xml = tmp_path / "ev.xml"
    assert main(["export", str(ev), "--format", "quakeml", "-o", str(xml)]) == 0
    capsys.readouterr()
    for argv, out in (
        (["cluster", str(ev), "--eta0", "1e-2"], fam),
        (["export", str(ev), "--format", "quakeml"], xml),
        (["detect", str(tmp_path / "run.nc"), "--threshold", "3.0"], ev),
    ):
        before, files = out.read_bytes(), sorted(tmp_path.iterdir())
        assert main([*argv, "-o", str(out)]) == 2
        err = _one_line_error(capsys, argv[0])
        assert f"-o {str(out)!r} exists" in err and "pass --overwrite to replace it" in err
        assert out.read_bytes() == before and sorted(tmp_path.iterdir()) == files
        assert main([*argv, "-o", str(out), "--overwrite"]) == 0
        assert sorted(tmp_path.iterdir()) == files  # replaced, no temporary file left
    assert len(read_catalog(ev)) == 0  # 3 m/s: above the rupture's peak


@pytest.mark.parametrize("command", ["cluster", "export"])
def test_a_catalogue_never_replaces_its_input_or_a_run_file(tmp_path, capsys, command):
    ev = write_catalog(_events(), tmp_path / "ev.csv")
    write_run(_one_rupture(), tmp_path / "run.nc")
    fmt = ["--format", "csv"] if command == "export" else []
    for target, says in ((ev, "is the input"), (tmp_path / "run.nc", "is an HDF5 file")):
        before = target.read_bytes()
        assert main([command, str(ev), *fmt, "-o", str(target), "--overwrite"]) == 2
        assert says in _one_line_error(capsys, command)
        assert target.read_bytes() == before


def test_two_writers_of_one_catalogue_never_share_a_temporary_file(tmp_path, monkeypatch):
    """Each writer writes under a name of its own and renames it: the last rename wins, a
    reader sees one writer's whole table, and a writer that fails leaves nothing behind."""
    from labquake._paths import partial_path

    path = tmp_path / "out.csv"
    assert partial_path(path) != partial_path(path)
    name = partial_path(path).name
    assert name.startswith("out.csv.") and name.endswith(".partial")
    write_catalog(_events(3), path)
    monkeypatch.setattr(pd.DataFrame, "to_csv", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        write_catalog(_events(5), path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.csv"]
    assert len(read_catalog(path)) == 3


def test_a_run_file_is_not_written_over_the_file_it_was_opened_from(tmp_path):
    from labquake.data_schema import open_run

    t = {"units": "s", "long_name": "time since the start of the run"}
    sigma1 = ("time", np.full(5, 1e8), {"units": "Pa", "long_name": "axial stress"})
    history = xr.Dataset({"sigma1": sigma1}, coords={"time": ("time", np.arange(5.0), t)})
    write_run(_one_rupture(), tmp_path / "run.nc", groups={"history": history})
    before = (tmp_path / "run.nc").read_bytes()
    with open_run(tmp_path / "run.nc") as ds, pytest.raises(SchemaError, match="read from"):
        write_run(ds, tmp_path / "run.nc")
    assert (tmp_path / "run.nc").read_bytes() == before
    # a Dataset rebuilt from the file's variables has lost the Dataset's encoding, not theirs
    with open_run(tmp_path / "run.nc") as ds:
        note = ("x", np.zeros(ds.sizes["x"]), {"units": "1", "long_name": "a user's column"})
        extra = xr.Dataset({"note": note}, coords={"x": ds["x"]})
        rebuilt = xr.merge([ds, extra], combine_attrs="override")
        assert "source" not in rebuilt.encoding
        with pytest.raises(SchemaError, match=r"variable .* read from"):
            write_run(rebuilt, tmp_path / "run.nc")
        with pytest.raises(SchemaError, match="read from"):  # a group read from it, too
            write_run(_one_rupture(), tmp_path / "run.nc", groups={"history": open_run(
                tmp_path / "run.nc", group="history").load()})  # fmt: skip
    assert (tmp_path / "run.nc").read_bytes() == before
    write_run(_one_rupture(), tmp_path / "other.nc", groups={"history": history})  # elsewhere: fine


def test_write_run_replaces_a_simulation_s_run_file_only_when_asked(tmp_path):
    """``write_run`` replaces a file as ``to_netcdf`` does, but it replaced a simulation's
    run file (hours of computing, resumable) with whatever it was given, and a file that
    ``labquake simulate`` was still streaming (its rows then went to an unlinked file).  A
    simulation's run file now needs ``overwrite=True``; a file whose lock another writer
    holds is refused; both are left as they were."""
    from labquake._paths import run_file_lock

    simulated = _one_rupture()
    simulated.attrs.update(source="labquake.solver", status="stopped")
    path = tmp_path / "run.nc"
    write_run(simulated, path)
    before = path.read_bytes()
    with pytest.raises(FileExistsError, match=r"simulation's run file \(status 'stopped'\)"):
        write_run(_one_rupture(), path)
    assert path.read_bytes() == before
    with run_file_lock(path), pytest.raises(ValueError, match="being written by another"):
        write_run(_one_rupture(), path, overwrite=True)
    assert path.read_bytes() == before
    write_run(_one_rupture(), path, overwrite=True)
    assert xr.open_dataset(path, engine="h5netcdf").attrs["source"] != "labquake.solver"
    write_run(_one_rupture(2.0), path)  # not a simulation's: replaced, as to_netcdf does
    assert float(xr.open_dataset(path, engine="h5netcdf").slip_rate.max()) == 4.0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]  # (no lock left)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        write_run(_one_rupture(), tmp_path / "missing" / "run.nc")


def test_plot_replaces_figures_of_the_same_names_only_when_asked(tmp_path, capsys):
    """Two catalogues with one stem (a/ev.csv, b/ev.csv) would write the same figures into
    one folder: the second is refused, naming them, and --overwrite replaces them."""
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        write_catalog(_events(12 if sub == "a" else 20), tmp_path / sub / "ev.csv")
    figs = tmp_path / "figs"
    assert main(["plot", str(tmp_path / "a" / "ev.csv"), "-o", str(figs)]) == 0
    first = {p.name: p.read_bytes() for p in figs.iterdir()}
    assert "ev_scaling.png" in first
    capsys.readouterr()
    assert main(["plot", str(tmp_path / "b" / "ev.csv"), "-o", str(figs)]) == 2
    err = _one_line_error(capsys, "plot")
    assert "holds figures of these names already: " in err and "ev_scaling.png" in err
    assert {p.name: p.read_bytes() for p in figs.iterdir()} == first
    assert main(["plot", str(tmp_path / "b" / "ev.csv"), "-o", str(figs), "--overwrite"]) == 0
    after = {p.name: p.read_bytes() for p in figs.iterdir()}
    assert set(after) == set(first) and after["ev_scaling.png"] != first["ev_scaling.png"]


@pytest.mark.parametrize("value", [-0.01, float("nan"), "fast"])
def test_a_bad_loading_velocity_attribute_is_named_not_taken_for_a_missing_one(value):
    ds = _one_rupture()
    ds.attrs["loading_velocity"] = value
    with pytest.raises(ValueError, match=rf"the run's 'loading_velocity' attribute is "
                       rf"{re.escape(repr(value))}; expected a loading velocity >= 0"):  # fmt: skip
        catalogue_run(ds)


@pytest.mark.parametrize("key, value", [("shear_modulus", 30.0), ("density", 2.7)])
def test_a_modulus_or_density_in_another_unit_is_warned_about(key, value):
    from labquake.data_schema import validate_run

    ds = _one_rupture()
    ds.attrs[key] = value
    with pytest.warns(UserWarning, match=rf"attribute '{key}' is {value!r} .* outside any "
                      r"solid sample's .* is it in another unit\?"):  # fmt: skip
        validate_run(ds)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        validate_run(_one_rupture())  # 30 GPa (and no density): nothing to say


@pytest.mark.parametrize(
    "column, field, message",
    [("n_stations", "3.7", r"column 'n_stations', row 1 \(line \d+\): 3.7; expected an integer"),
     ("n_stations", "", r"row 1 \(line \d+\): a missing value; expected an integer"),
     ("event_id", "1.600000000123456789e18", r"2\*\*53 or more\) has lost its last digits"),
     ("duration", "fast", r"column 'duration', row 1 \(line \d+\): 'fast'; expected a number"),
     ("truncated", "maybe", r"column 'truncated', row 1 \(line \d+\): 'maybe'; expected True")],
)  # fmt: skip
def test_a_catalogue_field_that_is_not_its_column_s_type_is_refused_by_row(
    tmp_path, column, field, message
):
    """An integer column's 3.7 was truncated to 3 and a large count in float notation
    rounded to other digits, silently; a word in a number column gave pandas' message
    without the file, column or row.  Each is now an error naming file, column, row, line
    and value; an integer written as 4.0 is still read as 4."""
    path = tmp_path / "ev.csv"
    write_catalog(_events(3), path)
    lines = path.read_text().splitlines()
    head = next(i for i, line in enumerate(lines) if not line.startswith("#"))
    at = lines[head].split(",").index(column)

    def edit(value):
        fields = lines[head + 2].split(",")
        fields[at] = value
        path.write_text("\n".join([*lines[: head + 2], ",".join(fields), *lines[head + 3 :]]))

    edit(field)
    with pytest.raises(SchemaError, match=rf"ev.csv: .*{message}"):
        read_catalog(path)
    if column == "n_stations":
        edit("4.0")
        assert read_catalog(path)["n_stations"].tolist()[1] == 4


# ------------------------------------------------ 4. what a catalogue writer never does
def test_a_catalogue_writer_never_replaces_a_run_file(tmp_path):
    """``overwrite=True`` (the default) replaced a simulation's run file with text when
    the format was given and the name was the run file's."""
    import h5py

    from labquake.catalog import write_quakeml

    run = tmp_path / "run.nc"
    with h5py.File(run, "w") as f:
        f.attrs["source"] = "labquake.solver"
        f["slip_rate"] = np.zeros((3, 2))
    held = run.read_bytes()
    with pytest.raises(FileExistsError, match=r"write_catalog: '.*run\.nc' is an HDF5 file "
                                              r"\(a run file or a checkpoint\)"):
        write_catalog(_events(), run, format="csv")
    with pytest.raises(FileExistsError, match=r"write_quakeml: '.*run\.nc' is an HDF5 file"):
        write_quakeml(_events(), run)
    assert run.read_bytes() == held
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.nc"]
    # a catalogue it replaces, as asked
    old = write_catalog(_events(2), tmp_path / "old.csv")
    assert len(read_catalog(write_catalog(_events(3), old))) == 3


@pytest.mark.parametrize("column, value, match", [
    ("t_start", np.nan, r"event_id 1: 't_start' is nan; expected a finite value"),
    ("moment", -5.0, r"event_id 1: 'moment' = -5\.0 N m; expected a finite value >= 0"),
    ("x_hypo", np.inf, r"event_id 1: 'x_hypo' is inf; expected a finite value"),
])  # fmt: skip
def test_a_table_the_schema_refuses_is_neither_written_nor_read_nor_clustered(
    tmp_path, column, value, match
):
    """The readers and the clustering checked only ids and the end before the start: a
    NaN start, a negative moment, an infinite hypocentre went through every one."""
    from labquake.catalog import cluster_events

    ev = _events()
    ev.loc[1, column] = value
    if column == "moment":
        ev.loc[1, "magnitude"] = np.nan
    with pytest.raises(SchemaError, match=match):
        validate_catalog(ev)
    with pytest.raises(SchemaError, match="^write_catalog: " + match):
        write_catalog(ev, tmp_path / "bad.csv")
    assert list(tmp_path.iterdir()) == []
    path = write_catalog_unchecked(ev, tmp_path / "bad.csv")
    with pytest.raises(SchemaError, match="^bad.csv: " + match):
        read_catalog(path)
    with pytest.raises(SchemaError, match="^cluster_events: " + match):
        cluster_events(ev)
    # a subset of a catalogue (ids not 0..N-1) is no error for a writer
    subset = _events()[lambda e: e.event_id != 1]
    assert read_catalog(write_catalog(subset, tmp_path / "subset.csv")).event_id.tolist() == [
        0, 2, 3]  # fmt: skip


def test_a_catalogue_of_another_schema_version_is_refused(tmp_path):
    """The version on a catalogue's first line was written and never read back."""
    ev = _events()
    ev.attrs["schema_version"] = "1"
    path = write_catalog(ev, tmp_path / "cat.csv")
    assert path.read_text().startswith("# labquake catalogue, schema_version 1\n")
    text = path.read_text().replace("schema_version 1", "schema_version 7", 1)
    (tmp_path / "v7.csv").write_text(text)
    with pytest.raises(SchemaError, match=r"^v7.csv: its first line gives catalogue "
                                          r"schema_version '7'; this labquake reads "
                                          r"schema_version '1'"):  # fmt: skip
        read_catalog(tmp_path / "v7.csv")
    attrs = json.loads(text.splitlines()[1][len("# attrs: ") :])
    assert attrs["schema_version"] == "1"
    lines = path.read_text().splitlines(keepends=True)
    lines[1] = "# attrs: " + json.dumps({**attrs, "schema_version": "2"}) + "\n"
    (tmp_path / "a2.csv").write_text("".join(lines))
    with pytest.raises(SchemaError, match=r"^a2.csv: attrs\['schema_version'\] gives "
                                          r"catalogue schema_version '2'"):  # fmt: skip
        read_catalog(tmp_path / "a2.csv")
    # a table whose attrs carry another version (a run file's, say) is written as this one
    ev = _events()
    ev.attrs["schema_version"] = "9"
    back = read_catalog(write_catalog(ev, tmp_path / "nine.csv"))
    assert back.attrs["schema_version"] == "1"
