r"""Does the fault lock and slip?  Measures of stick-slip from a run file and its catalogue.

All are computed over the loading stage (from the first ``history`` sample of stage 1;
a run whose history never reaches it, stopped or failed during the confinement, has no
loading stage: its fractions are NaN) and over the station-time of the fault record (the
span its stations cover):

* **locked fraction**: the share of station-time *outside events* (tributary weights)
  during which the fault slips slower than ``locked_factor`` × the loading velocity
  (default 0.1) in either sense (a station slipping backwards is not locked);
* **creep share**: the share of the loading stage's slip (:math:`\int V dt` summed over
  stations, tributary weights) that happens outside events;
* **resolved share**: the share of catalogued events that span at least 3 samples in time
  and 3 stations;
* **rupture speeds** against the plane-strain S- and P-wave speeds: how many fronts are
  faster than each at 95 % confidence (the catalogue's ``rupture_velocity_min``, which
  unresolved fronts have too; a catalogue without that column counts its point estimates,
  and its unresolved fits above both), and how many are unresolved;
* **large events** (extent ≥ ``large_extent`` of the span): the static drop of σ1 in the
  history across the event (the means of ``window`` [s] of history before its start and
  after its end), the shear-stress drop it implies on the fault plane (Eqs. 1–3,
  :math:`\Delta\tau = \Delta\sigma_1 \sin 2\theta / 2` at constant σ3; on a shear run,
  whose history has the plate's ``shear_stress_applied`` and whose σ1 is the servo's
  normal stress, the drop of that shear stress), beside the catalogue's ``stress_drop``.

"Outside events" is the complement of the events' space–time boxes
(``[t_start, t_end] × [x_min, x_max]``), so an event's whole box counts as slipping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from labquake.data_schema import time_weights

__all__ = ["StickSlip", "stick_slip"]


@dataclass(frozen=True)
class StickSlip:
    """Stick-slip measures of one run (module docstring).  NaN where not computable."""

    locked_fraction: float
    creep_share: float
    resolved_share: float
    n_events: int
    n_above_cs: int
    n_above_cp: int
    n_unresolved_velocity: int
    loading_start: float
    large_events: list = field(default_factory=list)  # dicts, one per large event

    def as_dict(self) -> dict:
        out = {k: getattr(self, k) for k in (
            "locked_fraction", "creep_share", "resolved_share", "n_events", "n_above_cs",
            "n_above_cp", "n_unresolved_velocity", "loading_start")}  # fmt: skip
        out["n_large_events"] = len(self.large_events)
        return out


def _event_mask(events, t, x) -> np.ndarray:
    mask = np.zeros((t.size, x.size), bool)
    for r in events.itertuples():
        i0, i1 = np.searchsorted(t, r.t_start, "left"), np.searchsorted(t, r.t_end, "right")
        j0, j1 = np.searchsorted(x, r.x_min, "left"), np.searchsorted(x, r.x_max, "right")
        mask[i0:i1, j0:j1] = True
    return mask


def _weights(a: np.ndarray) -> np.ndarray:
    return np.ones(1) if a.size == 1 else time_weights(a)


def _wave_speeds(attrs) -> tuple[float, float]:
    if "p_wave_speed" in attrs and "s_wave_speed" in attrs:
        return float(attrs["s_wave_speed"]), float(attrs["p_wave_speed"])
    from labquake.catalog import p_wave_speed

    c_p = p_wave_speed(attrs)
    try:
        c_s = math.sqrt(float(attrs["shear_modulus"]) / float(attrs["density"]))
    except (KeyError, TypeError, ValueError, ZeroDivisionError):
        c_s = math.nan
    return c_s, (math.nan if c_p is None else c_p)


def stick_slip(run, history, events, *, locked_factor=0.1, large_extent=0.9,
               window=2e-6, theta_deg=None) -> StickSlip:  # fmt: skip
    """Stick-slip measures of a run (module docstring).

    Parameters
    ----------
    run : xarray.Dataset
        Root group (``slip_rate``; attributes ``loading_velocity``, wave speeds or the
        moduli).
    history : xarray.Dataset
        ``history`` group (``stage``, ``sigma1``).
    events : pandas.DataFrame
        The run's catalogue.
    locked_factor : float
        Locked: slower than this × the loading velocity.
    large_extent : float
        Share of the span an event must cover to be large.
    window : float
        [s] of history averaged before and after a large event.
    theta_deg : float, optional
        Fault angle of Eqs. 1–3 (default the run's ``fault_angle_deg``, else 60°).
    """
    t = np.asarray(run["time"].values, float)
    x = np.asarray(run["x"].values, float)
    stage = np.asarray(history["stage"].values) if "stage" in history else None
    th = np.asarray(history["time"].values, float)
    if stage is None:  # (a history without stages: all of it is the loading)
        t0 = float(t[0]) if t.size else math.nan
    elif (stage >= 1).any():
        t0 = float(th[np.argmax(stage >= 1)])
    else:  # confinement only: no loading stage, no row of the record is measured
        t0 = math.inf
    rows = t >= t0
    v = np.asarray(run["slip_rate"].values, float)[rows]
    tt = t[rows]
    v_load = float(run.attrs.get("loading_velocity", math.nan))
    inside = _event_mask(events, tt, x) if len(events) else np.zeros(v.shape, bool)
    finite = np.isfinite(v)
    quiet = finite & ~inside
    # (one sample or one station has no tributary length: a unit weight)
    wt = _weights(tt)[:, None] * _weights(x)[None, :]
    # station-time weighted, as the creep share; backward slip is not locked either
    slow = quiet & (np.abs(np.where(finite, v, 0.0)) < locked_factor * v_load)
    quiet_time = float(np.sum(wt * quiet))
    locked = float(np.sum(wt * slow) / quiet_time) if quiet_time > 0 else math.nan
    if not (math.isfinite(v_load) and v_load > 0):  # (no loading rate: nothing to compare)
        locked = math.nan
    slip = np.where(finite, v, 0.0) * wt
    total = float(slip.sum())
    creep = float(slip[~inside].sum() / total) if total > 0 else math.nan
    n = len(events)
    dt = float(np.median(np.diff(t))) if t.size > 1 else math.nan
    if n:
        samples = np.rint(events["duration"].to_numpy(float) / dt) + 1
        resolved = float(np.mean((samples >= 3) & (events["n_stations"].to_numpy() >= 3)))
        # a front's speed above a wave speed at 95 % confidence; a catalogue without
        # the bound has point estimates, and its unresolved fits were above c_P
        bound = "rupture_velocity_min" in events
        vr = events["rupture_velocity_min" if bound else "rupture_velocity"].to_numpy(float)
    else:
        bound = True
        resolved, vr = math.nan, np.zeros(0)
    c_s, c_p = _wave_speeds(run.attrs)
    unresolved = (int(events["rupture_velocity_unresolved"].sum())
                  if "rupture_velocity_unresolved" in events else 0)  # fmt: skip
    theta = float(run.attrs.get("fault_angle_deg", 60.0)) if theta_deg is None else theta_deg
    span = x[-1] - x[0] if x.size > 1 else math.nan
    large = []
    s1 = np.asarray(history["sigma1"].values, float) if "sigma1" in history else None
    tau = (np.asarray(history["shear_stress_applied"].values, float)
           if "shear_stress_applied" in history else None)  # fmt: skip
    for r in events.itertuples():
        if not (r.extent >= large_extent * span) or s1 is None:
            continue
        before = (th >= r.t_start - window) & (th < r.t_start)
        after = (th > r.t_end) & (th <= r.t_end + window)
        if not before.any() or not after.any():
            d_s1 = d_tau = math.nan
        else:
            d_s1 = float(s1[before].mean() - s1[after].mean())
            d_tau = (0.5 * d_s1 * math.sin(2 * math.radians(theta)) if tau is None
                     else float(tau[before].mean() - tau[after].mean()))  # fmt: skip
        large.append({
            "event_id": int(r.event_id), "t_hypo": float(r.t_hypo), "extent": float(r.extent),
            "sigma1_drop": d_s1, "tau_drop_history": d_tau,
            "stress_drop_catalogue": float(r.stress_drop),
        })  # fmt: skip
    return StickSlip(
        locked_fraction=locked, creep_share=creep, resolved_share=resolved, n_events=n,
        n_above_cs=int(np.sum(vr > c_s)) + (0 if bound else unresolved),
        n_above_cp=int(np.sum(vr > c_p)) + (0 if bound else unresolved),
        n_unresolved_velocity=unresolved, loading_start=t0, large_events=large,
    )  # fmt: skip
