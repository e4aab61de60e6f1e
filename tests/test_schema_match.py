"""A catalogue is checked to be its run's (``labquake.data_schema.check_catalogue_of_run``):
the run it was detected from, by ``run_id``, and inside the run's record; ``labquake plot``
and ``labquake report`` refuse another run's before drawing anything."""

import numpy as np
import pytest

from labquake.catalog import detect_events
from labquake.cli import main
from labquake.data_schema import check_catalogue_of_run, open_run, read_catalog, write_catalog

from .test_report import _tiny_run


def _with_run_id(path, run_id):
    import h5py

    with h5py.File(path, "a") as f:
        f.attrs["run_id"] = run_id
    return path


def test_a_catalogue_carries_its_run_s_id_through_its_file(tmp_path):
    path = _with_run_id(_tiny_run(tmp_path / "a.nc", groups=()), "a" * 32)
    events = detect_events(open_run(path), 2.5)
    assert events.attrs["run_id"] == "a" * 32
    write_catalog(events, tmp_path / "a.csv")
    assert read_catalog(tmp_path / "a.csv").attrs["run_id"] == "a" * 32
    # a run file without one (another tool's): a catalogue without one
    bare = _tiny_run(tmp_path / "bare.nc", groups=())
    assert "run_id" not in detect_events(open_run(bare), 2.5).attrs


def test_another_run_s_catalogue_is_refused_by_id_even_inside_the_record(tmp_path):
    # two runs of the same record (a run simulated again): only the ids tell them apart
    a = _with_run_id(_tiny_run(tmp_path / "a.nc", groups=()), "a" * 32)
    b = _with_run_id(_tiny_run(tmp_path / "b.nc", groups=()), "b" * 32)
    events_b = detect_events(open_run(b), 2.5)
    with pytest.raises(ValueError, match=f"catalogue 'b.csv' was detected from the run "
                                         f"{'b' * 32}, and 'a.nc' is the run {'a' * 32}: "
                                         "the catalogue of another run"):  # fmt: skip
        check_catalogue_of_run(open_run(a), events_b, "'b.csv'", "a.nc")
    check_catalogue_of_run(open_run(b), events_b, "'b.csv'", "b.nc")  # its own
    # without an id (QuakeML, another tool): the record's span decides
    plain = events_b.copy()
    plain.attrs = {k: v for k, v in events_b.attrs.items() if k != "run_id"}
    check_catalogue_of_run(open_run(a), plain)
    later = plain.copy()
    later["t_end"] = later["t_end"] + 1.0
    with pytest.raises(ValueError, match=r"event 0 has t_end = .* outside the record of the "
                                         r"run file"):  # fmt: skip
        check_catalogue_of_run(open_run(a), later)


def test_plot_and_report_refuse_another_run_s_catalogue_before_drawing(tmp_path, capsys):
    a = _with_run_id(_tiny_run(tmp_path / "a.nc", groups=()), "a" * 32)
    b = _with_run_id(_tiny_run(tmp_path / "b.nc", groups=()), "b" * 32)
    write_catalog(detect_events(open_run(b), 2.5), tmp_path / "b.csv")
    figures = tmp_path / "fig"
    assert main(["plot", str(a), "--events", str(tmp_path / "b.csv"), "-o", str(figures)]) == 2
    err = capsys.readouterr().err
    assert "was detected from the run " + "b" * 32 in err and "'a.nc' is the run" in err
    assert not list(figures.glob("*.png"))
    assert main(["report", str(a), "--events", str(tmp_path / "b.csv"), "-o",
                 str(tmp_path / "rep")]) == 2  # fmt: skip
    assert "the catalogue of another run" in capsys.readouterr().err
    assert not (tmp_path / "rep").exists()
    # a catalogue outside the record, without an id: refused by plot too (it drew the other
    # run's events over a sliver of this one's record)
    events = read_catalog(tmp_path / "b.csv")
    events.attrs.pop("run_id")
    events[["t_start", "t_hypo", "t_end"]] += 1.0
    write_catalog(events, tmp_path / "later.csv")
    assert main(["plot", str(a), "--events", str(tmp_path / "later.csv"), "-o",
                 str(figures)]) == 2  # fmt: skip
    assert "outside the record of the run file 'a.nc'" in capsys.readouterr().err
    assert not list(figures.glob("*.png"))
    # its own: drawn
    write_catalog(detect_events(open_run(a), 2.5), tmp_path / "a.csv")
    assert main(["plot", str(a), "--events", str(tmp_path / "a.csv"), "-o", str(figures)]) == 0
    assert (figures / "a_slip_rate.png").stat().st_size > 0
    assert np.isfinite(read_catalog(tmp_path / "a.csv")["t_hypo"]).all()
