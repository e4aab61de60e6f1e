"""Whether a catalogue is the one of a run file: made from it, and inside its record.

A figure or a report of a run drawn with another run's catalogue looks like a result: its
events land at times and places of the other run.  :func:`check_catalogue_of_run` refuses
that before anything is drawn or measured, from what the two carry:

* the run's identity: a run file of the solver has a root attribute ``run_id`` (kept
  through a resume), and a catalogue detected from it (``labquake detect``,
  ``labquake run``, a sweep) has the same one in ``attrs["run_id"]``; two that differ are
  two runs;
* the record's span: every event's times inside the run's ``time`` and its positions
  inside its stations ``x``, one sample or station spacing of slack (a catalogue without
  a ``run_id``: written by another tool, read from QuakeML, or from a run file without
  one).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["check_catalogue_of_run"]


def _name(events, given) -> str:
    if given is not None:
        return str(given)
    return "(a DataFrame)"


def check_catalogue_of_run(run, events, catalogue_name=None, run_name=None) -> None:
    """Refuse a catalogue that is not the one of ``run``.

    Parameters
    ----------
    run : xarray.Dataset
        The run file's root group (:func:`~labquake.data_schema.open_run`).
    events : pandas.DataFrame
        The catalogue.
    catalogue_name, run_name : str, optional
        How the messages name the two (their files).

    Raises
    ------
    ValueError
        The catalogue names another run (``attrs["run_id"]``), or one of its events lies
        outside the run's record: naming the event, its column and value, and the run's
        span.
    """
    cat = _name(events, catalogue_name)
    where = repr(str(run_name)) if run_name is not None else "the run file"
    mine, theirs = run.attrs.get("run_id"), events.attrs.get("run_id")
    if mine is not None and theirs is not None and str(mine) != str(theirs):
        raise ValueError(
            f"catalogue {cat} was detected from the run {theirs}, and {where} is the run "
            f"{mine}: the catalogue of another run (a scene simulated again is a new run, "
            "with its own run_id, even where its bits are the same); expected its own "
            f"(labquake detect {Path(str(run_name)).name if run_name else 'RUN'}), or none to "
            "detect its events"
        )
    if not len(events):
        return
    for coord, columns, unit in (("time", ("t_start", "t_hypo", "t_end"), "s"),
                                 ("x", ("x_min", "x_hypo", "x_max"), "m")):  # fmt: skip
        if coord not in run.variables or run[coord].size == 0:
            continue
        c = np.asarray(run[coord].values, np.float64)
        slack = float(np.max(np.diff(c))) if c.size > 1 else 0.0
        lo, hi = float(c[0]) - slack, float(c[-1]) + slack
        for column in columns:
            if column not in events.columns:
                continue
            value = np.asarray(events[column], np.float64)
            outside = np.flatnonzero(np.isfinite(value) & ((value < lo) | (value > hi)))
            if not outside.size:
                continue
            i = int(outside[0])
            ids = events["event_id"] if "event_id" in events.columns else range(len(events))
            more = f" (and {outside.size - 1} more events)" if outside.size > 1 else ""
            raise ValueError(
                f"catalogue {cat}: event {int(list(ids)[i])} has {column} = {value[i]:.6g} "
                f"{unit}{more}, outside the record of the run file {where} ({coord} = "
                f"{c[0]:.6g} to {c[-1]:.6g} {unit}); expected the catalogue of this run "
                f"(labquake detect {run_name if run_name else 'RUN'}), or none to detect its "
                "events"
            )
