"""``labquake report``: run files measured the way the paper measures its runs, beside the
paper's values, with the figures a lab-quake researcher expects.

:func:`measure` reads one run file (and its catalogue, or detects and clusters one) and
computes every quantity of :data:`PAPER_VALUES` with :mod:`labquake.stats` (and
:func:`labquake.stats.friction_summary`); :func:`report` does it for one or several
runs, writes ``report.csv``, ``report.md`` and the figures into a folder and returns a
:class:`Report`.  Nothing in the table is typed in: the run's values come from the files,
the paper's from :data:`PAPER_VALUES`, the one table of them, each with its figure or
section.  The paper is Mollon, Aubry & Schubnel, *Laboratory earthquakes simulations –
typical events, fault damage, and gouge production* (the seed paper); its runs are the
S- and M-faults of its Table 2 at full scale.  ``docs/report.md`` says what each row is.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from labquake import report_triaxial
from labquake._paths import add_out_option, partial_in_use, partial_path
from labquake._report_table import (
    Measurement,
    NotAvailable,
    NotAvailableError,
    PaperValue,
    Report,
    _close,
    _config,
    _figure_lines,
    _loading,
    _markdown_table,
    _need,
    _open_group,
    _table,
    _try,
    format_table,
    format_value,
)

_NO = None  # the paper gives no number
PAPER_VALUES: tuple[PaperValue, ...] = (
    # -- the run's scale (paper: Table 2 and Section III, six runs S45 ... M180) --
    PaperValue("scene", "scale", "scene", "", "S45, S90, S180, M45, M90, M180", _NO, _NO,
               "Sect. III"),
    PaperValue("sample_size", "scale", "sample width × height", "mm",
               "4 × 8 (S), 10 × 20 (M)", _NO, _NO, "Table 2"),
    PaperValue("fault_length", "scale", "fault length", "mm", "≈ 6 (S), ≈ 16 (M)", 6.0, 16.0,
               "Table 2"),
    PaperValue("grain_size", "scale", "grain size d", "µm", "≈ 10", 10.0, 10.0, "Table 2"),
    PaperValue("n_grains", "scale", "grains", "1", "≈ 31 000 (S), ≈ 83 000 (M)", 31e3, 83e3,
               "Table 2"),
    PaperValue("sigma3", "scale", "confining stress σ3", "MPa", "45, 90, 180", 45.0, 180.0,
               "Sect. III, Table 2"),
    PaperValue("loading_velocity", "scale", "upper plate velocity", "mm/s",
               "40 (S), 100 (M)", 40.0, 100.0, "Table 2"),
    PaperValue("strain_rate", "scale", "axial strain rate of the sample, loading stage", "1/s",
               "≈ 5.0 (2.5 between the plates)", 5.0, 5.0, "Table 2, Sect. III"),
    PaperValue("simulated_time", "scale", "simulated time", "ms", "5", 5.0, 5.0, "Sect. III"),
    PaperValue("final_axial_strain", "scale", "final axial strain ε1", "%", "≈ 2.5", 2.5, 2.5,
               "Sect. III"),
    PaperValue("final_mean_slip", "scale", "final mean slip", "µm", "≈ 200 (S), ≈ 500 (M)",
               200.0, 500.0, "Sect. III"),
    # -- friction (Section IV) --
    PaperValue("first_peak", "friction", "first friction peak (Eq. 6)", "1",
               "0.3–0.4, larger on S- than on M-faults", 0.3, 0.4, "Sect. IV, Figs. 9, 10D"),
    PaperValue("first_peak_strain", "friction", "axial strain at the first peak", "%",
               "no number in the text (curves of Fig. 9 only)", _NO, _NO, "Fig. 9"),
    PaperValue("stick_slip_low", "friction", "stick-slip friction after the peak, 10th pct",
               "1", "around 0.2–0.3", 0.2, 0.3, "Sect. IV, Figs. 9, 10C"),
    PaperValue("stick_slip_high", "friction", "stick-slip friction after the peak, 90th pct",
               "1", "around 0.2–0.3", 0.2, 0.3, "Sect. IV, Figs. 9, 10C"),
    # -- the catalogue (the paper has none: Section VIII names it as future work) --
    PaperValue("threshold", "events", "detection threshold on slip rate", "m/s",
               "no catalogue (events read off σ1 and the velocity field)", _NO, _NO,
               "Sects. V, VIII"),
    PaperValue("n_events", "events", "events", "1",
               "“a very large number”, not counted", _NO, _NO, "Sect. IV, Fig. 9 insert"),
    PaperValue("n_families", "events", "families (mainshocks)", "1",
               "one foreshock–mainshock–aftershock sequence described, not counted", _NO, _NO,
               "Sect. V, Fig. 13"),
    PaperValue("magnitude_min", "events", "smallest magnitude Mw", "1", "not given", _NO, _NO,
               "—"),
    PaperValue("magnitude_max", "events", "largest magnitude Mw", "1", "not given", _NO, _NO,
               "—"),
    PaperValue("b_value", "events", "b-value (Mc by maximum curvature)", "1", "not given",
               _NO, _NO, "—"),
    # -- the largest event (paper: the first mainshock of M180) --
    PaperValue("largest_extent", "largest event", "largest event: extent", "mm",
               "the whole fault (M180: ≈ 16)", _NO, _NO, "Sect. V, Fig. 12A"),
    PaperValue("largest_extent_fraction", "largest event",
               "largest event: extent / span of the stations", "%",
               "100 (“the entire fault slipped”)", 100.0, 100.0, "Sect. V, Fig. 12A"),
    PaperValue("largest_slip_mean", "largest event", "largest event: mean slip", "µm",
               "≈ 25 (M180)", 25.0, 25.0, "Sects. V, VII.1, Fig. 12A"),
    PaperValue("largest_slip_max", "largest event", "largest event: largest station slip",
               "µm", "not given", _NO, _NO, "—"),
    PaperValue("largest_peak_slip_rate", "largest event", "largest event: peak slip rate",
               "m/s", "≈ 10 (M180)", 10.0, 10.0, "Sect. VII.1, Fig. 13C"),
    PaperValue("largest_duration", "largest event", "largest event: duration", "µs",
               "≈ 10 (M180)", 10.0, 10.0, "Sect. VII.1"),
    PaperValue("largest_rupture_velocity", "largest event", "largest event: rupture velocity",
               "m/s", "not given", _NO, _NO, "—"),
    PaperValue("largest_stress_drop", "largest event", "largest event: stress drop Δσ_A",
               "MPa", "≈ 30 averaged on the fault (M180); σ1 drops ≈ 36", 30.0, 30.0,
               "Sect. VII.1, Fig. 12A"),
    # -- does the fault lock and slip? (Sections IV, VII.1; labquake.stats.stick_slip) --
    PaperValue("locked_fraction", "stick-slip",
               "locked fraction: station-time outside events slower than 0.1 V_load", "%",
               "“completely locked” before the first mainshock, “until the fault locks "
               "again” after it", _NO, _NO, "Sect. VII.1"),
    PaperValue("creep_share", "stick-slip", "share of the loading-stage slip outside events",
               "%", "no creep described", _NO, _NO, "Sect. VII.1"),
    PaperValue("resolved_share", "stick-slip",
               "events spanning >= 3 samples and >= 3 stations", "%", "no catalogue", _NO,
               _NO, "—"),
    PaperValue("n_above_cs", "stick-slip",
               "rupture fronts above c_S at 95 % confidence", "1",
               "not given", _NO, _NO, "—"),
    PaperValue("n_above_cp", "stick-slip",
               "rupture fronts above c_P at 95 % confidence (reported unresolved)", "1",
               "none possible", 0.0, 0.0, "—"),
    PaperValue("n_large_events", "stick-slip", "events over >= 90 % of the span", "1",
               "“some of which concerning the whole fault”", _NO, _NO, "Sect. VII.1"),
    PaperValue("large_sigma1_drop", "stick-slip",
               "σ1 drop across the event over >= 90 % of the span with the largest shear-stress "
               "drop (history)", "MPa",
               "≈ 36 at the first mainshock (M180)", 36.0, 36.0, "Sect. VII.1, Fig. 9"),
    PaperValue("large_tau_drop", "stick-slip",
               "its shear-stress drop on the fault plane (Eqs. 1–3 from σ1; shear: the plate's)",
               "MPa",
               "≈ 30 averaged on the fault (M180)", 30.0, 30.0, "Sect. VII.1, Fig. 12A"),
    PaperValue("large_stress_drop", "stick-slip",
               "the same event's catalogue stress drop Δσ_A", "MPa",
               "≈ 30 averaged on the fault (M180)", 30.0, 30.0, "Sect. VII.1, Fig. 12A"),
    # -- damage and shear accommodation (Section VI) --
    PaperValue("broken_fraction", "interface", "bonds broken at the end", "%", "not given",
               _NO, _NO, "—"),
    PaperValue("damage_thickness", "interface", "damage thickness T_D at the end (D > 0.4)",
               "µm", "≈ 100–200 at 5 ms (10–20 grains), larger at larger σ3", 100.0, 200.0,
               "Sect. VII.3, Fig. 17C"),
    PaperValue("damage_rate", "interface", "dT_D/dε1, mature stage (Eq. 7)", "µm/µstrain",
               "∝ σ3 (numbers only in Fig. 17E)", _NO, _NO, "Sect. VI, Fig. 17E"),
    PaperValue("damage_rate_per_sigma3", "interface", "dT_D/dε1 / σ3 (Eq. 8)",
               "µm/µstrain/GPa", "one value for every σ3 and size (no number)", _NO, _NO,
               "Sect. VI, Eq. 8"),
    PaperValue("shear_thickness", "interface",
               "shear thickness T_S at the end (rate > 0.2 max)", "µm",
               "no number; independent of σ3, larger on M-faults", _NO, _NO,
               "Sect. VI, Fig. 17D"),
    PaperValue("shear_rate", "interface", "dT_S/dU, mature stage (Eq. 9)", "1",
               "≈ 0.004, independent of σ3 and size", 0.004, 0.004,
               "Sects. VI, VII.3, Fig. 17F"),
    PaperValue("wear_rate", "interface", "wear rate 10⁶ dT_S/dU", "µm/m", "≈ 4000", 4000.0,
               4000.0, "Sect. VII.3 (from Fig. 17F)"),
    # -- stress heterogeneity along the fault (Sections V, VII.4) --
    PaperValue("correlation_length_early", "stress",
               "correlation length of σ_nt/σ_nn along the fault, before the first peak", "µm",
               "no number: weak spots of several hundred µm", _NO, _NO,
               "Sect. VII.4, Fig. 11B"),
    PaperValue("correlation_length_late", "stress",
               "correlation length of σ_nt/σ_nn along the fault, last 20 % of the run", "µm",
               "no number: grows as cycles accumulate; stress patches ≈ 200–400 µm", _NO, _NO,
               "Sect. V, Figs. 11D, 12A"),
)  # fmt: skip
"""The report's rows with the paper's values.  ``low``/``high`` are the paper's numbers in the
row's unit (a range over its runs where they differ), ``None`` where it gives none."""

PAPER = {row.key: row for row in PAPER_VALUES}

LATE_FRACTION = 0.2  # the last fraction of the record for the late correlation length


def _first_peak_time(history, peak, strain):
    stage = np.asarray(history["stage"].values) >= 1
    eps = np.asarray(history["axial_strain"].values, float)[stage]
    t = np.asarray(history["time"].values, float)[stage]
    # (the peak is found on smoothed friction, so the strain is what locates it)
    hit = np.flatnonzero(eps == strain)
    return float(t[hit[0]]) if hit.size else math.nan


def _uniform_stresses(run, rows):
    """σ_nt, σ_nn on ``rows`` of the record at uniformly spaced stations (interpolated when
    the stations are not uniform), and the station positions."""
    x = np.asarray(run["x"].values, float)
    tau = np.asarray(run["shear_stress"].isel(time=rows).transpose("time", "x").values, float)
    sig = np.asarray(run["normal_stress"].isel(time=rows).transpose("time", "x").values, float)
    dx = np.diff(x)
    if x.size >= 3 and np.max(np.abs(dx - dx.mean())) > 1e-6 * dx.mean():
        grid = np.linspace(x[0], x[-1], x.size)
        tau = np.array([np.interp(grid, x, r) for r in tau])
        sig = np.array([np.interp(grid, x, r) for r in sig])
        x = grid
    return tau, sig, x


def _check_events_span(run, events, name: str, run_name: str) -> None:
    """A catalogue given for a run must be its own
    (:func:`labquake.data_schema.check_catalogue_of_run`: the same ``run_id``, every event
    inside the run's record), else ``ValueError`` naming what differs (the catalogue of
    another run, or of a file that was replaced, would be measured against this one's
    record without a word)."""
    from labquake.data_schema import check_catalogue_of_run

    if isinstance(run, NotAvailable):
        return
    check_catalogue_of_run(run, events, name, run_name)


def _catalogue_name(events) -> str:
    return repr(str(events)) if isinstance(events, (str, Path)) else "(a DataFrame)"


def _events_for(run, path, events, threshold, values, notes):
    """The catalogue: read, or made by :func:`labquake.catalog.catalogue_run` (thresholds
    from the loading velocity and the noise floor unless ``threshold`` is given)."""
    from labquake.catalog import catalogue_run, cluster_events
    from labquake.data_schema import read_catalog

    if events is not None:
        ev = read_catalog(events) if isinstance(events, (str, Path)) else events
        _check_events_span(run, ev, _catalogue_name(events), Path(path).name)
        source = f"read from {events}" if isinstance(events, (str, Path)) else "given"
        if "threshold" in getattr(ev, "attrs", {}):
            values["threshold"] = float(ev.attrs["threshold"])
        else:
            values["threshold"] = NotAvailable("the catalogue does not say")
    else:
        if isinstance(run, NotAvailable):
            raise NotAvailableError(f"no catalogue and no fault record ({run.reason})")
        if "slip_rate" not in run:
            raise NotAvailableError("no catalogue and no slip_rate in the run file")
        try:
            # the one catalogue step, as labquake run makes it (labquake.catalog.catalogue)
            ev = catalogue_run(path, threshold=threshold)
        except ValueError as exc:
            raise NotAvailableError(f"no catalogue given and none can be made ({exc})") from None
        values["threshold"] = float(ev.attrs["threshold"])
        source = (f"detected in {Path(path).name} at {values['threshold']:.3g} m/s "
                  f"({ev.attrs['detection_rule']}; loading stage, events of at least 3 "
                  f"samples and {ev.attrs['detection_min_stations']} stations, stress drops "
                  f"over {ev.attrs['detection_stress_window']} samples each side), clustered")
    if len(ev) > 1 and not {"family_id", "role"} <= set(ev.columns):
        ev = cluster_events(ev)
        source += ", clustered"
    notes.append(source)
    return ev


def measure(path, events=None, *, threshold=None, label=None) -> Measurement:
    """Measure one run file as the paper measures its runs.

    Parameters
    ----------
    path : path
        Run file (contract v1).  Groups it lacks make their rows
        :class:`NotAvailable` (with the reason), not an error.
    events : path or pandas.DataFrame, optional
        Its catalogue (a ``ValueError`` when it was detected from another run, or an
        event's times or positions lie outside the run's record); by default events are detected
        where the slip rate exceeds ``threshold`` and clustered.
    threshold : float, optional
        Detection threshold [m/s] without a catalogue; default the larger of 5 x the
        run's ``loading_velocity`` and its noise floor + 6 σ
        (:func:`labquake.catalog.catalogue_run`).
    label : str, optional
        Column name of the run in the table; default the file's stem.

    Returns
    -------
    Measurement
        ``values`` in SI (the wear rate in µm/m); open datasets in ``data`` (closed by
        :func:`report`, or call :func:`close`).
    """
    from labquake.stats import (
        catalogue_b_value,
        correlation_length,
        damage_rate,
        friction_summary,
        shear_thickness_rate,
        thickness_series,
        wear_rate,
    )

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    data: dict = {}
    run = _open_group(path, None, data)
    if isinstance(run, NotAvailable):
        raise ValueError(f"{path.name}: not a run file: {run.reason}")
    history = _open_group(path, "history", data)
    interface = _open_group(path, "interface", data)
    grains = _open_group(path, "grains", data)
    if not isinstance(history, NotAvailable):
        history = _loading(history)
    data.update(run=run, history=history, interface=interface, grains=grains)
    attrs = dict(run.attrs)
    config = _config(attrs)
    values: dict = {}
    notes: list = []

    # -- scale --
    values["scene"] = str(attrs.get("scene", config.get("name", attrs.get("source", "?"))))

    def size():
        if "width" not in config or "height" not in config:
            raise NotAvailableError("no width/height in the run's config")
        return f"{1e3 * config['width']:g} × {1e3 * config['height']:g}"

    _try(values, "sample_size", size)

    def fault_length():
        if "fault_length" in attrs:
            return float(attrs["fault_length"])
        if "x" in run:
            x = run["x"].values
            return float(x[-1] - x[0])
        raise NotAvailableError("no fault_length attribute and no stations")

    _try(values, "fault_length", fault_length)

    def from_config(key, attr=None):
        def get():
            if attr and attr in attrs:
                return float(attrs[attr])
            if key in config:
                return float(config[key])
            raise NotAvailableError(f"no {key} in the run's attributes or config")

        return get

    _try(values, "grain_size", from_config("grain_size"))

    def n_grains():
        if "n_grains" in attrs:
            return float(attrs["n_grains"])
        return float(_need(grains, "no n_grains attribute and no grains group").sizes["grain"])

    _try(values, "n_grains", n_grains)

    def sigma3():
        if "sigma3" in attrs:
            return float(attrs["sigma3"])
        h = _need(history, "no sigma3 attribute")
        if "sigma3" not in h:
            raise NotAvailableError("no sigma3 attribute or history")
        return float(np.nanmedian(h["sigma3"].values))

    _try(values, "sigma3", sigma3)
    _try(values, "loading_velocity", from_config("plate_velocity", "loading_velocity"))

    def loading_history():
        h = _need(history, "no history group")
        stage = np.asarray(h["stage"].values) >= 1  # (1 everywhere in a file without stages)
        if not stage.any():
            raise NotAvailableError("the run ends before its loading stage")
        return h, stage

    def strain_rate():
        h, stage = loading_history()
        t = np.asarray(h["time"].values, float)[stage]
        eps = np.asarray(h["axial_strain"].values, float)[stage]
        if t.size < 2:
            raise NotAvailableError("fewer than 2 loading samples")
        return float(np.polyfit(t, eps, 1)[0])

    _try(values, "strain_rate", strain_rate)

    def simulated():
        h = history if not isinstance(history, NotAvailable) else run
        return float(np.asarray(h["time"].values, float)[-1])

    _try(values, "simulated_time", simulated)
    _try(values, "final_axial_strain",
         lambda: float(loading_history()[0]["axial_strain"].values[-1]))  # fmt: skip

    def final_slip():
        if not isinstance(interface, NotAvailable) and "mean_slip" in interface:
            return float(interface["mean_slip"].values[-1])
        if "slip" in run:
            return float(np.nanmean(run["slip"].isel(time=-1).values))
        raise NotAvailableError("no mean_slip in interface and no slip record")

    _try(values, "final_mean_slip", final_slip)

    # -- friction --
    def friction():
        h = _need(history, "no history group")
        for name in ("friction_fault", "axial_strain"):
            if name not in h:
                raise NotAvailableError(f"history lacks {name!r}")
        peak, strain, (lo, hi) = friction_summary(h)
        data["first_peak_time"] = _first_peak_time(h, peak, strain)
        return peak, strain, lo, hi

    _try(values, ("first_peak", "first_peak_strain", "stick_slip_low", "stick_slip_high"),
         friction)  # fmt: skip

    # -- events --
    ev = None
    try:
        ev = _events_for(run, path, events, threshold, values, notes)
    except NotAvailableError as exc:
        for key in (
            "threshold",
            "n_events",
            "n_families",
            "magnitude_min",
            "magnitude_max",
            "b_value",
            *(r.key for r in PAPER_VALUES if r.section == "largest event"),
        ):
            values[key] = NotAvailable(str(exc))
        notes.append(f"no catalogue: {exc}")
    if ev is not None:
        values["n_events"] = float(len(ev))

        def families():
            if "role" not in ev:
                raise NotAvailableError("the catalogue is not clustered")
            return float(np.sum(ev["role"].astype(str) == "mainshock"))

        _try(values, "n_families", families)
        mags = ev["magnitude"].to_numpy(float) if "magnitude" in ev else np.zeros(0)
        mags = mags[np.isfinite(mags)]

        def magnitudes():
            if not mags.size:
                raise NotAvailableError("no events with a magnitude")
            return float(mags.min()), float(mags.max())

        _try(values, ("magnitude_min", "magnitude_max"), magnitudes)

        def b():
            fit = catalogue_b_value(mags)
            if fit.reason:
                raise NotAvailableError(fit.reason)
            data["mc"] = fit.mc
            return fit.b

        _try(values, "b_value", b)

        def largest():
            if not len(ev):
                raise NotAvailableError("no events")
            rank = ev["moment"] if "moment" in ev and ev["moment"].notna().any() else None
            if rank is None:
                raise NotAvailableError("no event moments")
            row = ev.loc[rank.idxmax()]
            span = float(run["x"].values[-1] - run["x"].values[0]) if "x" in run else math.nan
            data["largest_id"] = int(row.get("event_id", -1))

            def col(name):
                return float(row[name]) if name in row.index else math.nan

            return (col("extent"), col("extent") / span if span > 0 else math.nan,
                    col("slip_mean"), col("slip_max"), col("peak_slip_rate"), col("duration"),
                    col("rupture_velocity"), col("stress_drop"))  # fmt: skip

        _try(values, [r.key for r in PAPER_VALUES if r.section == "largest event"], largest)

        def stick():
            from labquake.stats import stick_slip

            if "slip_rate" not in run:
                raise NotAvailableError("no slip_rate record")
            m = stick_slip(run, _need(history, "no history group"), ev)
            # the largest by its shear-stress drop (Eqs. 1-3 from σ1; a shear run's plate τ)
            def drop(e):
                return e["tau_drop_history"] if math.isfinite(e["tau_drop_history"]) else -math.inf

            big = max(m.large_events, key=drop, default=None)
            nan = math.nan
            data["stick_slip"] = m
            return (m.locked_fraction, m.creep_share, m.resolved_share, float(m.n_above_cs),
                    float(m.n_above_cp), float(len(m.large_events)),
                    big["sigma1_drop"] if big else nan, big["tau_drop_history"] if big else nan,
                    big["stress_drop_catalogue"] if big else nan)  # fmt: skip

        _try(values, [r.key for r in PAPER_VALUES if r.section == "stick-slip"], stick)
    else:
        for r in PAPER_VALUES:
            if r.section == "stick-slip":
                values[r.key] = NotAvailable("no catalogue")
    data["events"] = ev

    # -- interface --
    def broken():
        h = _need(history, "no history group")
        if "broken_fraction" not in h:
            raise NotAvailableError("history lacks 'broken_fraction'")
        return float(h["broken_fraction"].values[-1])

    _try(values, "broken_fraction", broken)
    series = None
    try:
        full = thickness_series(_need(interface, "no interface group"))
        # the isotropic stage (no axial strain yet) is left out of the growth fits
        loading = full[full["axial_strain"] > 0] if "axial_strain" in full else full
        series = loading if len(loading) >= 5 else full
        series.attrs = full.attrs
    except (NotAvailableError, ValueError, KeyError) as exc:
        reason = str(exc) if isinstance(exc, NotAvailableError) else f"{exc}"
        for key in (
            "damage_thickness",
            "damage_rate",
            "damage_rate_per_sigma3",
            "shear_thickness",
            "shear_rate",
            "wear_rate",
        ):
            values[key] = NotAvailable(reason)
    data["thickness_series"] = series
    if series is not None:
        for key, column in (("damage_thickness", "damage_thickness"),
                            ("shear_thickness", "shear_thickness")):  # fmt: skip
            _try(values, key, lambda column=column: float(series[column].iloc[-1]))

        def d_rate():
            fit = damage_rate(series)
            data["damage_fit"] = fit
            return fit.rate

        _try(values, "damage_rate", d_rate)

        def d_rate_sigma3():
            rate, s3 = values["damage_rate"], values["sigma3"]
            _need(rate, "no damage rate")
            return float(rate) / float(_need(s3, "no sigma3"))

        _try(values, "damage_rate_per_sigma3", d_rate_sigma3)

        def s_rate():
            fit = shear_thickness_rate(series)
            data["shear_fit"] = fit
            if not math.isfinite(fit.rate):
                raise NotAvailableError(f"dT_S/dU is {fit.rate!r}: no fit of the shear "
                                        "thickness against the mean slip")  # fmt: skip
            if not fit.rate > 0:
                # (thinning as the fault slips is no wear: a number beside the paper's
                # growth rate would read as one)
                raise NotAvailableError(
                    f"the shear thickness falls as the fault slips on the mature stage "
                    f"(dT_S/dU = {fit.rate:.3g} ± {fit.rate_err:.2g} over U = "
                    f"{1e6 * fit.x_start:.3g} to {1e6 * fit.x_end:.3g} µm): no growth, no wear"
                )
            return fit.rate

        _try(values, "shear_rate", s_rate)

        def w_rate():
            _need(values["shear_rate"], "no shear-thickness growth rate")
            return float(wear_rate(series))

        _try(values, "wear_rate", w_rate)

    # -- stress correlation length along the fault --
    def correlation():
        for name in ("shear_stress", "normal_stress", "x"):
            if name not in run:
                raise NotAvailableError(f"the run file has no {name!r}")
        t = np.asarray(run["time"].values, float)
        t0 = t[0]
        t_peak = data.get("first_peak_time", math.nan)
        if not isinstance(history, NotAvailable):
            stage = np.asarray(history["stage"].values) >= 1
            if stage.any():
                t0 = float(np.asarray(history["time"].values, float)[stage][0])
        early = np.flatnonzero((t >= t0) & (t <= t_peak)) if np.isfinite(t_peak) else []
        late = np.flatnonzero(t >= t[-1] - LATE_FRACTION * (t[-1] - t0))
        out = []
        for rows in (early, late):
            if len(rows) == 0:
                out.append(
                    NotAvailable(
                        "no first friction peak" if rows is early else "no samples in the window"
                    )
                )
                continue
            tau, sig, x = _uniform_stresses(run, rows)
            lengths = correlation_length(tau, sig, x)
            ok = np.isfinite(lengths)
            out.append(float(np.median(lengths[ok])) if ok.any() else NotAvailable(
                "the autocorrelation never falls to 1/e within the fault"))  # fmt: skip
        return tuple(out)

    _try(values, ("correlation_length_early", "correlation_length_late"), correlation)
    m = Measurement(path, label or path.stem, values, ev, "; ".join(notes), data, PAPER)
    return m


def close(measurement: Measurement) -> None:
    """Close the datasets a :func:`measure` left open."""
    _close(measurement.data.pop("_open", []))


# -- formatting --------------------------------------------------------------------------


# -- figures -------------------------------------------------------------------------------

FIGURES = (
    ("friction", "Friction (Eq. 6 on the fault, Eqs. 1–3 from σ1, σ3) against axial strain "
                 "and time, events marked"),
    ("stress_history", "σ1 and σ3 against time (events marked) and σ1 against axial strain"),
    ("slip_rate_spacetime", "Slip rate along the fault against time, events outlined, "
                            "hypocentres starred"),
    ("damage_profile", "Damage profile across the interface against time, ±T_D/2 and ±T_S/2"),
    ("thickness_growth", "T_D against axial strain and T_S against mean slip, with the "
                         "mature-stage fits (Eqs. 7, 9)"),
    ("damage_map", "Grain damage at a few times, grains drawn as polygons"),
    ("frequency_magnitude", "Frequency–magnitude distribution with the Gutenberg–Richter fit"),
    ("scaling", "Moment against duration and extent, stress drop against moment"),
    ("family_timelines", "Families against time, members by role"),
)  # fmt: skip


def _damage_profile_figure(m):
    from labquake.stats import plots

    interface = _need(m.data["interface"], "no interface group")
    run = m.data["run"]
    tau = None
    if "shear_stress" in run:
        tau = (run["time"].values,
               np.nanmean(run["shear_stress"].transpose("time", "x").values, axis=1))  # fmt: skip
    fig = plots.plot_damage_profiles(interface, shear_stress=tau)
    full = m.data.get("thickness_series")
    if full is not None and "shear_thickness" in full:
        ax = fig.axes[0]
        t, half = 1e3 * full["snapshot_time"].to_numpy(float), 0.5e6 * full["shear_thickness"]
        ax.plot(t, half, "m:", lw=1.2, label="±T_S/2 (shear rate > 0.2 max)")
        ax.plot(t, -half, "m:", lw=1.2)
        ax.legend(fontsize=8, loc="upper left")
    return fig


def _figure_builders(m):
    from labquake.stats import DELTA_M, bin_magnitudes, plots

    d, ev = m.data, m.events

    def need_events():
        if ev is None:
            raise NotAvailableError("no catalogue")
        if not len(ev):
            raise NotAvailableError("the catalogue has no events")
        return ev

    def damage_map():
        grains = _need(d["grains"], "no grains group")
        n = grains.sizes["snapshot"]
        shown = sorted({0, n // 3, (2 * n) // 3, n - 1})
        return plots.plot_damage_map(grains, shown)

    def fmd():
        mags = need_events()["magnitude"].to_numpy(float)
        mags = mags[np.isfinite(mags)]
        if mags.size < 2:
            raise NotAvailableError(f"{mags.size} magnitudes")
        return plots.plot_frequency_magnitude(bin_magnitudes(mags, DELTA_M), DELTA_M,
                                              mc=d.get("mc"))  # fmt: skip

    def thickness():
        series = _need(d.get("thickness_series"), "no interface group")
        return plots.plot_thickness_growth(series, d.get("damage_fit"), d.get("shear_fit"))

    return {
        "friction": lambda: plots.plot_friction_history(
            _need(d["history"], "no history group"), ev
        ),
        "stress_history": lambda: plots.plot_stress_history(
            _need(d["history"], "no history group"), ev
        ),
        "slip_rate_spacetime": lambda: plots.plot_slip_rate_spacetime(d["run"], ev),
        "damage_profile": lambda: _damage_profile_figure(m),
        "thickness_growth": thickness,
        "damage_map": damage_map,
        "frequency_magnitude": fmd,
        "scaling": lambda: plots.plot_scaling(need_events()),
        "family_timelines": lambda: plots.plot_family_timelines(need_events()),
    }


def _trend_frame(measurements):
    import pandas as pd

    keys = ("sigma3", "first_peak", "stick_slip_low", "stick_slip_high", "damage_thickness",
            "damage_rate", "shear_thickness", "shear_rate")  # fmt: skip
    rows = []
    for m in measurements:
        row = {k: (m.values[k] if isinstance(m.values.get(k), float) else math.nan)
               for k in keys}  # fmt: skip
        size = m.values.get("sample_size")
        row["group"] = f"{size} mm" if isinstance(size, str) else m.label
        rows.append(row)
    return pd.DataFrame(rows)


def _paper_bands():
    bands = {}
    for panel, key in (
        ("first_peak", "first_peak"),
        ("stick_slip", "stick_slip_low"),
        ("damage_thickness", "damage_thickness"),
        ("shear_rate", "shear_rate"),
        ("damage_rate", "damage_rate"),
        ("shear_thickness", "shear_thickness"),
    ):
        spec = PAPER[key]
        if spec.low is not None:
            bands[panel] = (spec.low, spec.high)
    return bands


# -- the report ----------------------------------------------------------------------------


def _folder_of(label: str) -> str:
    """The folder of a run's figures in a report of several runs: its label, with ``/``
    and ``\\`` as ``_``."""
    return label.replace("/", "_").replace("\\", "_")


# the report table's own columns: no run's label may be one of them
TABLE_COLUMNS = ("key", "section", "quantity", "unit", "paper", "source")
# Report.figures' keys of the figures of several runs together: not a run's label either
COMBINED_KEYS = ("trends", "campaign")


def _labels(paths, labels):
    if labels is not None:
        labels = [str(lab) for lab in labels]
        if len(labels) != len(paths):
            raise ValueError(f"{len(labels)} labels for {len(paths)} run files")
        if len(set(labels)) != len(labels):
            raise ValueError(f"labels must differ; got {list(labels)}")
        for lab in labels:
            if lab in TABLE_COLUMNS:
                raise ValueError(f"label {lab!r} is a column of the report's table "
                                 f"({', '.join(TABLE_COLUMNS)}): its run's values would "
                                 "replace that column; choose another label")  # fmt: skip
            if lab in COMBINED_KEYS:
                raise ValueError(f"label {lab!r} names the figures of the runs together "
                                 f"({', '.join(COMBINED_KEYS)}); choose another label")
        folders: dict = {}
        for lab in labels:
            folder = _folder_of(lab)
            if folder.strip(".") == "" or "\0" in folder:
                raise ValueError(f"label {lab!r} cannot name the folder of its run's figures "
                                 "(its folder would be the report's own, or above it); "
                                 "expected a name with a letter or digit")  # fmt: skip
            if folder in folders:
                raise ValueError(f"labels {folders[folder]!r} and {lab!r} would share the "
                                 f"folder {folder!r} of their figures; expected labels that "
                                 "differ in more than '/'")  # fmt: skip
            folders[folder] = lab
        return labels
    # (a stem that is a column of the table, paper.nc's: the file's name instead)
    out = [p.name if p.stem in (*TABLE_COLUMNS, *COMBINED_KEYS) else p.stem for p in paths]
    if len(set(out)) < len(out):  # runs/<id>/run.nc: the folder names them
        out = [f"{p.parent.name}/{p.stem}" if p.parent.name else p.stem for p in paths]
    seen: dict = {}
    for i, lab in enumerate(out):
        seen[lab] = seen.get(lab, 0) + 1
        if seen[lab] > 1:
            out[i] = f"{lab}#{seen[lab]}"
    return out


def report(runs, out_dir, *, events=None, threshold=None, labels=None, dpi: int = 110,
           keep_figures: bool = False, progress=None,
           overwrite: bool = True) -> Report:  # fmt: skip
    """Measure run files against the paper; write ``report.csv``, ``report.md`` and figures.

    Parameters
    ----------
    runs : path or sequence of paths
        Run files.
    out_dir : path
        Output folder (created).  One run: figures ``DIR/<name>.png``; several: in
        ``DIR/<label>/`` each, and ``DIR/trends.png`` (the measures against σ3).
    events : path or DataFrame, or a sequence of them (one per run, None to detect)
        Catalogues; without one a run's events are detected at ``threshold`` (default the
        larger of 5 x its loading velocity and its noise floor + 6 σ) and clustered.
    threshold : float, optional
        Detection threshold [m/s] where no catalogue is given.
    labels : sequence of str, optional
        Column names of the runs; default the file stems (with their folder when stems repeat).
    dpi : int
        Resolution of the PNG files.
    keep_figures : bool
        Keep the matplotlib Figures in ``Report.figure_objects`` (tests); by default they
        are dropped once saved.
    progress : callable, optional
        Called with a line of text as each run and figure is done.
    overwrite : bool
        What to do with the outputs of an earlier report in ``out_dir`` (its tables,
        figures and per-run folders, :func:`earlier_report`): replaced (default; removed
        once the new report is whole, so that none of its figures stays beside the new
        ones, and kept as they were where the new one fails), or, with False, a
        ``FileExistsError`` naming them (``labquake report`` without ``--overwrite``).
        One report at a time writes into a folder (a second is refused).

    Returns
    -------
    Report
    """
    import matplotlib

    matplotlib.use("Agg")
    paths = [Path(runs)] if isinstance(runs, (str, Path)) else [Path(p) for p in runs]
    if not paths:
        raise ValueError("no run files")
    if events is None:
        events = [None] * len(paths)
    elif isinstance(events, (str, Path)) or hasattr(events, "columns"):
        if len(paths) != 1:
            raise ValueError("several run files: give one catalogue per run (or none)")
        events = [events]
    events = list(events)
    if len(events) != len(paths):
        raise ValueError(f"{len(events)} catalogues for {len(paths)} run files")
    if not 10 <= int(dpi) <= 1200:
        raise ValueError(f"dpi is {dpi!r}; expected 10 to 1200")
    for p in paths:
        if not p.exists():
            raise FileNotFoundError(f"run file {str(p)!r} does not exist")
    for e in events:
        if isinstance(e, (str, Path)) and not Path(e).exists():
            raise FileNotFoundError(f"catalogue {str(e)!r} does not exist")
    triaxial = _triaxial_runs(paths)
    if triaxial:
        given = [str(e) if isinstance(e, (str, Path)) else "a DataFrame" for e in events
                 if e is not None]  # fmt: skip
        if given:
            raise ValueError(f"catalogue {given[0]} given for a triaxial run: a triaxial run "
                             "has no fault and no slip events (its report measures its "
                             "strength); give no catalogue")  # fmt: skip
        if threshold is not None:
            raise ValueError(f"threshold is {threshold!r} for triaxial runs: a triaxial run "
                             "has no slip events to detect; leave it out")  # fmt: skip
    names = _labels(paths, labels)
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is a file")
    for path, ev in zip(paths, events, strict=True):  # each catalogue is its run's: before any work
        if ev is not None:
            _check_given_events(path, ev)
    if not overwrite:
        _refuse_earlier(out)  # (before the lock, which creates its file)
    from labquake._folders import folder_lock

    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out, "labquake report"):
        return _write_report(paths, events, names, out, threshold, dpi, keep_figures,
                             progress, overwrite, triaxial)  # fmt: skip


def _triaxial_runs(paths) -> bool:
    """Whether the run files are triaxial runs (True) or fault runs (False); a mix of the
    two is refused (their reports measure different things), naming one of each."""
    kinds = {}
    for p in paths:
        try:
            kinds[p] = report_triaxial.is_triaxial(p)
        except OSError as exc:
            raise ValueError(f"{p.name}: not a run file (netCDF-4/HDF5): {exc}") from None
    if len(set(kinds.values())) > 1:
        tri = next(p for p, k in kinds.items() if k)
        fault = next(p for p, k in kinds.items() if not k)
        raise ValueError(f"{tri.name} is a triaxial run and {fault.name} a fault run: their "
                         "reports measure different things (a strength, slip events); "
                         "report them separately")  # fmt: skip
    return bool(kinds) and next(iter(kinds.values()))


def _write_report(paths, events, names, out, threshold, dpi, keep_figures, progress,
                  overwrite, triaxial=False) -> Report:  # fmt: skip
    """:func:`report`'s work, in its folder (locked): the new report is written whole into
    a staging folder beside the old one, which is replaced only once the new one is done
    (a report that fails, or is killed, leaves the earlier one as it was)."""
    if not overwrite:
        _refuse_earlier(out)
    earlier = earlier_report(out)
    for stale in out.glob(".report.*.partial"):  # a killed report's (the folder is locked)
        shutil.rmtree(stale, ignore_errors=True)
    stage = partial_path(out / ".report")
    staged = []  # (staged file, its place)

    def place(target: Path) -> Path:
        tmp = stage / target.relative_to(out)
        tmp.parent.mkdir(parents=True, exist_ok=True)
        staged.append((tmp, target))
        return tmp

    say = progress or (lambda line: None)
    seconds: dict = {}
    clock = time.perf_counter()
    measurements, figures, objects = [], {}, {}
    try:
        for path, ev, name in zip(paths, events, names, strict=True):
            t0 = time.perf_counter()
            if triaxial:
                m = report_triaxial.measure(path, label=name)
            else:
                m = measure(path, ev, threshold=threshold, label=name)
            measurements.append(m)
            seconds[f"{name}: measure"] = time.perf_counter() - t0
            folder = out if len(paths) == 1 else out / _folder_of(name)
            figures[name], objects[name] = {}, {}
            t0 = time.perf_counter()
            builders = (report_triaxial.figure_builders(m) if triaxial
                        else _figure_builders(m))  # fmt: skip
            _draw(builders, folder, figures[name], objects[name], place, dpi, keep_figures,
                  say)  # fmt: skip
            seconds[f"{name}: figures"] = time.perf_counter() - t0
        table = _table(measurements, report_triaxial.CALIBRATION_VALUES if triaxial
                       else PAPER_VALUES)  # fmt: skip
        fit = report_triaxial.envelope(measurements) if triaxial else None
        if triaxial and len(measurements) > 1:
            figures["campaign"], objects["campaign"] = {}, {}
            _draw(report_triaxial.combined_builders(measurements, fit), out,
                  figures["campaign"], objects["campaign"], place, dpi, keep_figures, say)
        elif len(measurements) > 1:
            from labquake.stats import plots

            fig = plots.plot_sigma3_trends(_trend_frame(measurements), paper=_paper_bands())
            target = out / "trends.png"
            fig.savefig(place(target), dpi=dpi, format="png")
            figures["trends"] = {"trends": target}
            if keep_figures:
                objects["trends"] = {"trends": fig}
            say(str(target))
        csv = out / "report.csv"
        table.to_csv(place(csv), index=False)
        seconds["total"] = time.perf_counter() - clock
        md = out / "report.md"
        text = (report_triaxial.markdown(measurements, table, figures, out, seconds, fit,
                                         _markdown_table) if triaxial
                else _markdown(measurements, table, figures, out, seconds))  # fmt: skip
        place(md).write_text(text, encoding="utf-8")
        # the new report is whole: the earlier one's files go, the new ones take their place
        for p in earlier:
            p.unlink(missing_ok=True)
        for folder in sorted({p.parent for p in earlier} - {out}, reverse=True):
            with contextlib.suppress(OSError):  # (a folder that holds other files stays)
                folder.rmdir()
        for tmp, target in staged:
            target.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, target)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        for m in measurements:
            close(m)
    return Report(out, measurements, table, csv, md, figures, objects, seconds, fit)


def _draw(builders, folder, drawn, kept, place, dpi, keep_figures, say) -> None:
    """Draw each figure of ``builders`` into ``folder`` (staged by ``place``); ``drawn``
    gets its path or the :class:`NotAvailable` reason it could not be drawn."""
    for fig_name, build in builders.items():
        try:
            fig = build()
        except NotAvailableError as exc:
            drawn[fig_name] = NotAvailable(str(exc))
            continue
        except (ValueError, KeyError, ArithmeticError) as exc:
            # (one figure that cannot be drawn does not cost the report the others)
            drawn[fig_name] = NotAvailable(f"{type(exc).__name__}: {exc}")
            continue
        target = folder / f"{fig_name}.png"
        fig.savefig(place(target), dpi=dpi, format="png")
        drawn[fig_name] = target
        if keep_figures:
            kept[fig_name] = fig
        say(str(target))


def _refuse_earlier(out: Path) -> None:
    earlier = earlier_report(out)
    if earlier:
        listed = ", ".join(str(p.relative_to(out)) for p in earlier[:6])
        raise FileExistsError(
            f"{str(out)!r} holds an earlier report: {listed}"
            f"{' ...' if len(earlier) > 6 else ''}; pass --overwrite to replace it (its "
            "files are removed), or choose another folder (-o)"
        )


REPORT_FILES = ("report.csv", "report.md", "trends.png",
                *(f"{name}.png" for name, _ in report_triaxial.COMBINED_FIGURES))


def earlier_report(out) -> list:
    """The files of an earlier report in the folder ``out``: its tables, ``trends.png``,
    the figures it names (:data:`FIGURES`) there and in its per-run folders (a folder
    whose files are all such figures), and the temporary files a killed report left."""
    out = Path(out)
    if not out.is_dir():
        return []
    figures = {f"{name}.png" for name, _ in (*FIGURES, *report_triaxial.TRIAXIAL_FIGURES)}
    found = [out / n for n in (*REPORT_FILES, *sorted(figures)) if (out / n).is_file()]
    # a killed report's temporary files (not another live writer's, nor another command's)
    found += sorted(p for p in out.glob("*.partial")
                    if p.is_file() and _own_partial(p, (*REPORT_FILES, *figures)))  # fmt: skip
    if not found:
        return []  # not a report's folder: its subfolders are someone else's
    for sub in sorted(p for p in out.iterdir() if p.is_dir()):
        files = [p for p in sub.iterdir()]
        if files and all(p.is_file() and (p.name in figures or _own_partial(p, figures))
                         for p in files):  # fmt: skip
            found += sorted(files)
    return found


def _own_partial(path: Path, names) -> bool:
    """A temporary file of one of ``names`` whose writer is no longer running."""
    stem = path.name.split(".partial")[0]
    return (path.suffix == ".partial" and any(stem.startswith(f"{n}.") for n in names)
            and not partial_in_use(path))  # fmt: skip


def _scale_line(m) -> str:
    v = m.values

    def num(key, fmt):
        x = m.display(key)
        return fmt.format(format_value(x, key)) if isinstance(x, float) else None

    size = v.get("sample_size")
    parts = [
        f"{v['scene']}",
        f"{size} mm sample" if isinstance(size, str) else None,
        num("grain_size", "{} µm grains"),
        num("n_grains", "{} grains"),
        num("sigma3", "σ3 = {} MPa"),
        num("loading_velocity", "plate at {} mm/s"),
        num("simulated_time", "{} ms simulated"),
    ]
    return ", ".join(p for p in parts if p)


def _markdown(measurements, table, figures, out, seconds) -> str:
    labels = [m.label for m in measurements]
    lines = ["# labquake report", ""]
    for m in measurements:
        lines.append(f"* **{m.label}** (`{m.path}`): {_scale_line(m)}. Catalogue: "
                     f"{m.catalogue or 'none'}.")  # fmt: skip
    lines += [
        "",
        "Paper: Mollon, Aubry & Schubnel, *Laboratory earthquakes simulations – typical "
        "events, fault damage, and gouge production*; its values are those of its six "
        "full-scale runs (S- and M-faults at σ3 = 45, 90, 180 MPa, Table 2), with the figure "
        "or section they come from. Every run value is computed from the files by "
        "labquake.stats; 'not available' says what the files lack.",
        "",
        *_markdown_table(table, labels),
        "",
        "## Figures",
    ]
    for m in measurements:
        if len(measurements) > 1:
            lines += ["", f"### {m.label}"]
        lines += _figure_lines(figures[m.label], FIGURES, out)
    if "trends" in figures:
        lines += ["", "### Trends against σ3", "",
                  "First friction peak, stick-slip friction, T_D, dT_D/dε1, T_S and dT_S/dU "
                  "of the runs against σ3 (paper Figs. 10C–D, 17C–F; grey: the paper's "
                  "values where it gives numbers): [trends.png](trends.png)", "",
                  "![trends against sigma3](trends.png)"]  # fmt: skip
    lines += ["", f"Written in {seconds['total']:.1f} s."]
    return "\n".join(lines) + "\n"


# -- command line --------------------------------------------------------------------------


def add_report_parser(subparsers) -> None:
    """Register ``report`` on an argparse subparsers object."""
    p = subparsers.add_parser(
        "report",
        help="measure run files against the paper: table and figures",
        description="Measure one or several run files the way the paper measures its runs "
        "(friction peak and stick-slip range, events and the largest one, damage and shear "
        "thickness and their rates, wear rate, stress correlation length), beside the paper's "
        "values; write DIR/report.csv, DIR/report.md and the figures, and print the table. "
        "Without --events a run's events are detected as labquake run detects them (the "
        "larger of 5 x its loading velocity and the noise floor + 6 sigma) and "
        "clustered. Several runs: one column each and DIR/trends.png against sigma3. "
        "Triaxial runs are measured against the paper's calibration (Section II: peak "
        "strength and strain, initial modulus, compaction and dilatancy, damage and its "
        "localization); several: their curves side by side and the Mohr-Coulomb envelope "
        "of their peaks (DIR/calibration.png, DIR/envelope.png).",
    )
    p.add_argument("runs", nargs="+", help="run files (netCDF-4)")
    p.add_argument(
        "--events",
        nargs="+",
        default=None,
        help="catalogues, one per run file, in the same order ('-' to detect); one whose "
        "events lie outside its run's record (the catalogue of another run) is refused",
    )
    add_out_option(p, "out", default="report", metavar="DIR", help="output folder [report]")
    p.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="detection threshold [m/s] without a catalogue [the larger of 5 x the loading "
        "velocity and the noise floor + 6 sigma, as labquake run]",
    )
    p.add_argument("--labels", nargs="+", default=None, help="column names of the runs")
    p.add_argument("--dpi", type=int, default=110, help="resolution of the PNG files [110]")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an earlier report in the folder, its files removed first "
                   "(refused without)")  # fmt: skip
    p.set_defaults(func=run_report)  # fmt: skip


def _check_given_events(path: Path, events) -> None:
    """:func:`_check_events_span` of a catalogue (path or DataFrame) against its run file,
    before :func:`report` writes anything (a run file the report cannot read is said by
    :func:`measure`)."""
    from labquake.data_schema import read_catalog

    data: dict = {}
    run = _open_group(path, None, data)
    try:
        with warnings.catch_warnings():  # (the reader's warnings come once, from measure)
            warnings.simplefilter("ignore")
            ev = read_catalog(events) if isinstance(events, (str, Path)) else events
        _check_events_span(run, ev, _catalogue_name(events), path.name)
    finally:
        _close(data.get("_open", []))


def run_report(args) -> int:
    """``labquake report``: write the report and print its table."""
    events = args.events
    if events is not None:
        if len(events) != len(args.runs):
            raise ValueError(f"--events names {len(events)} catalogues for {len(args.runs)} "
                             "run files; give one per run ('-' to detect)")  # fmt: skip
        events = [None if e == "-" else e for e in events]
    if args.threshold is not None and not (math.isfinite(args.threshold) and args.threshold > 0):
        raise ValueError(f"--threshold is {args.threshold!r}; expected a positive slip rate")
    rep = report(args.runs, args.out, events=events, threshold=args.threshold,
                 labels=args.labels, dpi=args.dpi, overwrite=args.overwrite)  # fmt: skip
    labels = [m.label for m in rep.measurements]
    print(format_table(rep.table, labels))
    print()
    for figs in rep.figures.values():
        for name, target in figs.items():
            print(f"figure  {target}" if isinstance(target, Path) else f"figure  {name}: {target}")
    print(f"table   {rep.csv}\nreport  {rep.markdown}")
    print(f"written in {rep.seconds['total']:.1f} s", file=sys.stderr)
    return 0


__all__ = [
    "FIGURES", "PAPER", "PAPER_VALUES", "Measurement", "NotAvailable", "PaperValue", "Report",
    "add_report_parser", "close", "format_table", "format_value", "measure", "report",
    "run_report",
]  # fmt: skip
