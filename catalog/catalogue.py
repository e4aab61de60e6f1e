"""Catalogue one run: the one detection step of ``labquake run``, ``report``, ``sweep`` and
``detect`` without a threshold.

A run's catalogue is made in four steps, every choice of which is here:

1. **the window**: the loading stage (from the first ``history`` sample of stage 1); the
   isotropic stage, where the halves are pressed together, has no earthquakes;
2. **the noise floor** of the slip rate in that window
   (:func:`~labquake.catalog.noise.noise_floor`);
3. **the thresholds**: an event starts above
   ``max(loading_factor × V_load, median + noise_sigmas × σ)`` and grows above
   ``off_fraction`` × that (never below the floor's ``median + 2σ``; by default the same
   threshold: a lower one lets a creeping fault's fluctuations lengthen noise bursts into
   events); without a loading velocity, the noise alone;
4. **what an event is**: it spans at least ``min_duration_samples`` samples in time and
   ``min_stations`` stations (a burst of one sample at one to three stations is noise),
   and its stress drop is measured on ``stress_window`` [s] on each side (the sample
   rings; docs/detection.md).

Then families (:func:`~labquake.catalog.cluster_events`).  The defaults were chosen on
synthetic ruptures in the demo's own noise, on held-out seeds (docs/detection.md,
"Defaults", and ``benchmarks/bench_detect_defaults.py``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from .noise import NoiseFloor, noise_floor

__all__ = [
    "DETECTION_DEFAULTS",
    "DetectionDefaults",
    "DetectionPlan",
    "catalogue_flags",
    "catalogue_run",
    "describe_flags",
    "loading_start",
    "plan_detection",
]


@dataclass(frozen=True)
class DetectionDefaults:
    """How a run is catalogued when nothing else is said (module docstring)."""

    loading_factor: float = 5.0
    noise_sigmas: float = 6.0
    off_fraction: float = 1.0
    min_duration_samples: int = 3
    min_stations: int = 3
    stress_window: float = 2e-6  # [s] of stress averaged on each side of an event

    def __post_init__(self):
        for name in ("loading_factor", "noise_sigmas", "stress_window"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"detection default {name!r} is {value!r}; expected >= 0")
        if not 0.0 < self.off_fraction <= 1.0:
            raise ValueError(
                f"detection default 'off_fraction' is {self.off_fraction!r}; expected 0 < f <= 1"
            )
        for name in ("min_duration_samples", "min_stations"):
            value = getattr(self, name)
            if int(value) != value or value < 1:
                raise ValueError(f"detection default {name!r} is {value!r}; expected >= 1")


DETECTION_DEFAULTS = DetectionDefaults()


@dataclass(frozen=True)
class DetectionPlan:
    """The detection of one run, resolved: what :func:`catalogue_run` passes to
    :func:`~labquake.catalog.detect_events`, and why."""

    threshold: float
    threshold_off: float
    t_start: float | None
    options: dict = field(default_factory=dict)
    noise: NoiseFloor | None = None
    rule: str = ""

    def as_attrs(self) -> dict:
        """Flat catalogue attributes (``detection_*``, ``noise_*``)."""
        out = {
            "detection_rule": self.rule,
            "detection_start": math.nan if self.t_start is None else float(self.t_start),
            **{f"detection_{k}": v for k, v in self.options.items()},
        }
        if self.noise is not None:
            out.update(self.noise.as_attrs())
        return out


def loading_start(history) -> float | None:
    """Time of the first history sample of the loading stage (``stage`` = 1) [s]; ``inf``
    when the history has stages but the record ends before loading starts (a run stopped
    or killed in its isotropic stage: nothing of it is an earthquake); None when the
    history has no stage (a synthetic record)."""
    if history is None or "stage" not in history:
        return None
    stage = np.asarray(history["stage"].values)
    hit = np.flatnonzero(stage >= 1)
    return float(history["time"].values[hit[0]]) if hit.size else math.inf


def _open(run, history):
    from labquake.data_schema import open_run
    from labquake.data_schema.errors import MissingGroupError

    if isinstance(run, str | Path):
        path = Path(run)
        ds = open_run(path)
        if history is None:
            try:  # (no history: no loading stage known; a broken one is an error)
                history = open_run(path, group="history")
            except MissingGroupError:
                history = None
        return ds, history
    return run, history


def _loading_velocity(value) -> float | None:
    """The run's ``loading_velocity`` attribute [m/s]: None where absent; a number >= 0
    (0: a run without loading, whose threshold comes from its noise floor alone)."""
    if value is None:
        return None
    try:
        v = float(np.asarray(value).item())
    except (TypeError, ValueError):
        v = math.nan
    if not (math.isfinite(v) and v >= 0.0):
        raise ValueError(f"the run's 'loading_velocity' attribute is {value!r}; expected a "
                         "loading velocity >= 0 [m/s] (or give a threshold)")  # fmt: skip
    return v


def _sampling_interval(t: np.ndarray) -> float:
    return float(np.median(np.diff(t))) if t.size > 1 else math.nan


def plan_detection(run, history=None, *, threshold=None, threshold_off=None,
                   defaults: DetectionDefaults = DETECTION_DEFAULTS) -> DetectionPlan:  # fmt: skip
    """Resolve the thresholds, window and event criteria of one run (module docstring).

    Parameters
    ----------
    run : xarray.Dataset or path
        The run file's root group (``slip_rate`` on ``(time, x)``), or its path.
    history : xarray.Dataset, optional
        Its ``history`` group (read from the path when ``run`` is one): the loading stage's
        start.
    threshold, threshold_off : float, optional
        Given thresholds [m/s] replace the rule (the window and event criteria stay).
    defaults : DetectionDefaults
    """
    ds, history = _open(run, history)
    t = np.asarray(ds["time"].values, np.float64)
    t0 = loading_start(history)  # a record that ends before it: an empty window, no events
    dt = _sampling_interval(t)
    noise = None
    try:
        noise = noise_floor(ds, t_start=t0)
    except ValueError:
        noise = None  # too short a record: the thresholds need a loading velocity or a value
    v_load = _loading_velocity(ds.attrs.get("loading_velocity"))
    if threshold is None:
        parts, how = [], []
        if v_load is not None and v_load > 0:
            parts.append(defaults.loading_factor * v_load)
            how.append(f"{defaults.loading_factor:g} × the loading velocity")
        if noise is not None and noise.sigma > 0:
            parts.append(noise.level(defaults.noise_sigmas))
            how.append(f"the noise floor + {defaults.noise_sigmas:g} σ")
        if not parts:
            said = ("no 'loading_velocity' attribute" if v_load is None
                    else f"a 'loading_velocity' of {v_load!r} m/s")  # fmt: skip
            raise ValueError(
                f"no threshold given and none can be derived: the run has {said} and its "
                "slip rate no measurable noise floor; expected a threshold [m/s]"
            )
        threshold = max(parts)
        rule = "the larger of " + " and ".join(how) if len(how) > 1 else how[0]
    else:
        threshold = float(threshold)
        rule = "given"
    if threshold_off is None:
        floor = noise.level(2.0) if noise is not None else 0.0
        threshold_off = min(threshold, max(defaults.off_fraction * threshold, floor))
    options = {
        "min_duration": (defaults.min_duration_samples - 1) * dt * (1 - 1e-9)
        if math.isfinite(dt) else 0.0,
        "min_stations": int(defaults.min_stations),
        "stress_window": max(1, round(defaults.stress_window / dt)) if math.isfinite(dt) else 1,
    }  # fmt: skip
    return DetectionPlan(threshold=float(threshold), threshold_off=float(threshold_off),
                         t_start=t0, options=options, noise=noise, rule=rule)  # fmt: skip


def catalogue_run(run, history=None, *, threshold=None, threshold_off=None, cluster=True,
                  defaults: DetectionDefaults = DETECTION_DEFAULTS, **options):  # fmt: skip
    """Detect, measure and (with ``cluster``) group the events of one run.

    Parameters
    ----------
    run, history, threshold, threshold_off, defaults
        As :func:`plan_detection`.
    cluster : bool
        Add the family columns (:func:`~labquake.catalog.cluster_events`; a catalogue of
        one event is that event, isolated).
    **options
        Further :func:`~labquake.catalog.detect_events` options; they override the plan's.

    Returns
    -------
    pandas.DataFrame
        The catalogue; ``attrs`` also holds the plan (``detection_*``, ``noise_*``).
    """
    from .cluster import cluster_events
    from .detect import detect_events

    ds, history = _open(run, history)
    plan = plan_detection(ds, history, threshold=threshold, threshold_off=threshold_off,
                          defaults=defaults)  # fmt: skip
    window = ds
    if plan.t_start is not None:
        t = np.asarray(ds["time"].values, np.float64)
        window = ds.isel(time=slice(int(np.searchsorted(t, plan.t_start, side="left")), None))
    events = detect_events(window, plan.threshold, plan.threshold_off,
                           **{**plan.options, **options})  # fmt: skip
    attrs = dict(events.attrs)
    magnitudes = events["magnitude"].to_numpy(float)
    if cluster and not np.isfinite(magnitudes).all():
        # (a one-station record has no moment: detect_events warned; families need sizes)
        cluster = False
        attrs["families"] = ("not formed: "
                             f"{int(np.sum(~np.isfinite(magnitudes)))} of {len(events)} "
                             "events have no magnitude")  # fmt: skip
        warnings.warn(f"catalogue_run: {attrs['families']} (no moment: a record of one "
                      "station?), and the families' distances and sizes need every event's; "
                      "the catalogue has no family columns", UserWarning, stacklevel=2)  # fmt: skip
    if cluster:
        if len(events) > 1:
            events = cluster_events(events)
        else:
            events = events.assign(family_id=np.arange(len(events), dtype=np.int64),
                                   role="isolated", parent_id=np.int64(-1))  # fmt: skip
    from labquake.data_schema import column_units

    units = {**attrs.get("units", {}), **column_units(events.columns)}
    events.attrs = {**attrs, **events.attrs, **plan.as_attrs(), "units": units,
                    "detection_defaults": str(asdict(defaults))}  # fmt: skip
    return events


# energy columns whose negative estimates are flagged, with their symbols
_ENERGIES = (("energy_radiated", "E_R"), ("energy_fracture", "E_G"),
             ("energy_dissipated", "E_D"))  # fmt: skip


def catalogue_flags(events, loading_start: float | None = None) -> dict:
    """Count the events whose estimates a reader should know about before using them.

    None of them is an error, so none is hidden: a negative energy estimate (radiated,
    fracture or dissipated: the stress record's ringing and back-slip in the integrals), a
    negative stress drop (the stress rose over the rupture), a truncated event (cut by
    the record's or the fault's ends, or a long gap: its size is a lower bound), and,
    given ``loading_start`` [s], an event that starts before the loading stage (the
    isotropic stage's slip, which :func:`catalogue_run` leaves out).

    Returns
    -------
    dict
        ``n_events``, ``negative_energy`` (events with any negative energy estimate),
        ``negative`` ({symbol: count} per energy column), ``stress_increase``,
        ``truncated``, ``largest_truncated`` (the event of largest moment is truncated),
        ``truncated_by`` ({cause: count} from the column of that name, where there is one),
        ``before_loading`` and ``out_of_plane_width`` (from ``attrs``, NaN when absent).
    """
    n = len(events)
    negative, any_negative = {}, np.zeros(n, bool)
    for column, symbol in _ENERGIES:
        if column in events.columns:
            below = np.asarray(events[column], float) < 0
            negative[symbol] = int(below.sum())
            any_negative |= below
    stress_increase = 0
    if "stress_drop" in events.columns:
        stress_increase = int((np.asarray(events["stress_drop"], float) < 0).sum())
    truncated = largest = 0
    causes: dict[str, int] = {}
    if "truncated_by" in events.columns and n:
        for text in events["truncated_by"]:
            if not isinstance(text, str):  # (missing: a catalogue joined with an older one)
                continue
            for cause in text.split(", "):
                if cause not in ("none", ""):
                    causes[cause] = causes.get(cause, 0) + 1
    if "truncated" in events.columns and n:
        flags = np.asarray(events["truncated"], bool)
        truncated = int(flags.sum())
        if "moment" in events.columns and np.isfinite(np.asarray(events["moment"], float)).any():
            largest = bool(flags[int(np.nanargmax(np.asarray(events["moment"], float)))])
    before = 0
    if loading_start is not None and math.isfinite(loading_start) and "t_start" in events:
        before = int((np.asarray(events["t_start"], float) < loading_start).sum())
    width = events.attrs.get("out_of_plane_width", math.nan)
    return {"n_events": n, "negative_energy": int(any_negative.sum()), "negative": negative,
            "stress_increase": stress_increase, "truncated": truncated,
            "largest_truncated": bool(largest), "truncated_by": causes,
            "before_loading": before,
            "out_of_plane_width": float(width)}  # fmt: skip


def describe_flags(events, loading_start: float | None = None) -> str:
    """:func:`catalogue_flags` as a clause of a one-line summary ("" for no events), e.g.
    ``flagged: 2 with a negative energy estimate (E_R < 0: 2), 6 truncated (the largest
    too; by last station 4, record end 2); Mw for out_of_plane_width = 1 m``."""
    f = catalogue_flags(events, loading_start)
    if not f["n_events"]:
        return ""
    parts = []
    if f["negative_energy"]:
        each = ", ".join(f"{k} < 0: {v}" for k, v in f["negative"].items() if v)
        parts.append(f"{f['negative_energy']} with a negative energy estimate ({each})")
    if f["stress_increase"]:
        parts.append(f"{f['stress_increase']} with a stress increase (stress_drop < 0)")
    if f["truncated"]:
        said = ["the largest too"] if f["largest_truncated"] else []
        if f["truncated_by"]:
            said.append("by " + ", ".join(f"{cause} {k}" for cause, k in
                                          sorted(f["truncated_by"].items(),
                                                 key=lambda item: -item[1])))  # fmt: skip
        parts.append(f"{f['truncated']} truncated" + (f" ({'; '.join(said)})" if said else ""))
    if f["before_loading"]:
        parts.append(f"{f['before_loading']} before the loading stage (t < "
                     f"{loading_start:.4g} s)")  # fmt: skip
    text = "flagged: " + (", ".join(parts) if parts else "none")
    if math.isfinite(f["out_of_plane_width"]):
        text += f"; Mw for out_of_plane_width = {f['out_of_plane_width']:g} m"
    return text
