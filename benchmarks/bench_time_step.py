"""The time-step study of the demo: speed against error of the time step (and of the
output interval and grain size), against a half-step reference.

    python benchmarks/bench_time_step.py [--quick] [--out DIR] [--only CASE ...] [--fresh]
                                         [--restat] [--report]

Every case simulates the bundled ``demo`` scene (docs/fault.md) through the fault runner
and catalogues it as ``labquake run`` does (events above 5 x the loading velocity, stress
drops on ``DETECTION_DEFAULTS.stress_window`` means on each side).  The time step is a
fraction of the eigenvalue bound measured at the start (``SawcutRun.step_bound``, 1.94 ns on
the demo), chosen as ``output_interval / n`` for an integer ``n`` so that every case samples
the stations at the same instants (155 ns apart, the demo's rate: 100 steps of the default
1.55 ns); the history is recorded at every sample (the demo records every tenth), so that
the first friction peak and its strain are resolved to one sample.

Cases (``--only`` names; results are kept as one JSON file per case in ``--out``, beside
its run file, and a case already there is not run again unless ``--fresh``):

* ``step-0.4`` (the half-step reference, 0.775 ns), ``step-0.6``, ``step-0.8`` (the default),
  ``step-0.9``, ``step-1.0``: the step as that fraction of the bound;
* ``step-0.4+`` / ``step-0.4-``, ``step-0.8+`` / ``-``, ``step-1.0+`` / ``-``: those steps
  times 1 +/- 1e-6.  Stick-slip is chaotic: a change in the last bits gives another
  realisation of the same sample (same tessellation), so each of these steps has three, and
  their range is the run-to-run spread that a change of step must be compared with;
* ``seed-2``: the default step on another tessellation (``seed = 2``): the sample-to-sample
  spread, for scale;
* ``grain-40``, ``grain-70``: 40 and 70 um grains (``load_scene`` rescales k, delta_res,
  delta_loss and the contact margin with the grain size) at 0.8 of their own bound, beside
  ``step-0.8`` (50 um); the finest is the reference.

Steps above 0.8 x the bound cannot be asked for through the scene (``FaultRunner`` falls
back to 0.8 x bound); :class:`StepRunner` sets ``sim.dt`` and the sampling stride after the
runner is built, and writes the step used into the run file's attributes afterwards.  The
solver's own check after each contact rebuild (``Simulation.check_time_step``) still runs
(the eigenvalue bound measured again when the step exceeds the scaled Gershgorin one,
counted as ``eigen_checks``): a step the current contacts no longer allow stops the case
with ``TimeStepError``, which the table reports.

Tolerances (:func:`tolerance_verdicts`, on the median of each step's realisations against
the reference's median): the first friction peak and the axial strain of the first slip
within 2 % (relative) of the reference; each statistic after it (stick-slip range, number of
events, largest event, stress drops, broken bonds) within its run-to-run range, the largest
over the repeated steps.  (The first peak is not deterministic either: bonds break and
small events start well before it, and the 1e-6 realisations differ there by about 1 %.)

``--quick`` runs ``step-0.4``, ``step-0.8`` and ``step-1.0`` once each to 90 us (just past
the first friction drop at about 78 us; about five minutes): the first peak and the speed
only, with no spread.  ``--restat`` recomputes the statistics from the kept run files and
``--report`` prints the tables of the recorded cases without running any.  One process, one
thread; wall times are this machine's, medians where repeated, ratios taken within one
study.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

OUTPUT_INTERVAL = 155e-9  # [s] between station samples, the demo's (100 x 1.55 ns)
JITTER = 1e-6  # relative change of a step for its other realisations (run-to-run spread)
PEAK_TOLERANCE = 0.02  # relative, first friction peak and the strain of the first slip
DECIMATIONS = (1, 2, 4, 8)  # output-interval rows: every k-th station sample
REFERENCE = "step-0.4"
DEFAULT = "step-0.8"
REPEATED = (0.8, 0.4, 1.0)  # steps run three times (x 1, 1 + JITTER, 1 - JITTER)

# statistics after the first slip: compared with the run-to-run spread
CHAOTIC = (
    "stick_lo", "stick_hi", "n_events", "mw_max", "slip_max_um", "extent_max_mm",
    "drop_median_mpa", "drop_mean_mpa", "broken_fraction",
)  # fmt: skip
EARLY = (5e-6, 15e-6)  # [s] after the start of loading: before the realisations part
# the loading curve early on (deterministic) and up to the first slip: PEAK_TOLERANCE
DETERMINISTIC = ("sigma1_early", "broken_early", "first_peak", "first_peak_strain")


def cases(quick: bool) -> dict:
    """Case name -> keyword arguments of :func:`run_case`, in the order they are run."""
    if quick:
        return {f"step-{f:.1f}": {"factor": f} for f in (0.8, 0.4, 1.0)}
    out = {DEFAULT: {"factor": 0.8}, REFERENCE: {"factor": 0.4}}
    out["step-0.8+"] = {"factor": 0.8, "scale": 1 + JITTER}
    out["step-0.8-"] = {"factor": 0.8, "scale": 1 - JITTER}
    for f in (1.0, 0.9, 0.6):
        out[f"step-{f:.1f}"] = {"factor": f}
    out["seed-2"] = {"factor": 0.8, "overrides": {"seed": 2}}
    out["grain-70"] = {"factor": 0.8, "overrides": {"grain_size": 70e-6}}
    out["grain-40"] = {"factor": 0.8, "overrides": {"grain_size": 40e-6}}
    for f in REPEATED[1:]:
        out[f"step-{f:.1f}+"] = {"factor": f, "scale": 1 + JITTER}
        out[f"step-{f:.1f}-"] = {"factor": f, "scale": 1 - JITTER}
    # split damping (the contact dashpots integrated exactly after the step): its default,
    # 0.8 x its own bound (about twice the explicit one), three realisations
    split = {"damping": "split"}
    out["split-0.8"] = {"factor": 0.8, "overrides": split}
    out["split-0.8+"] = {"factor": 0.8, "scale": 1 + JITTER, "overrides": split}
    out["split-0.8-"] = {"factor": 0.8, "scale": 1 - JITTER, "overrides": split}
    out["split-0.4"] = {"factor": 0.4, "overrides": split}  # its half step (1.41 ns)
    return out


def _step_runner_class():
    from labquake.solver.drivers.fault import FaultRunner

    class StepRunner(FaultRunner):
        """A :class:`~labquake.solver.drivers.fault.FaultRunner` whose step is ``factor`` times the
        eigenvalue bound measured at the start (rounded to ``output_interval / n``), times
        ``scale``; stations sampled every ``output_interval``, history at every sample."""

        def __init__(self, scene, out_path, factor, scale=1.0):
            super().__init__(scene, out_path)
            bound = self.run.step_bound
            n = max(1, round(scene.output_interval / (factor * bound)))
            self.sim.dt = scene.output_interval / n * scale
            self.every = n
            if hasattr(self, "sampler"):  # stations sampled inside the time loop
                self.sampler.every = n
            self.hist_every = 1
            self.eigen_checks = 0  # eigenvalue bounds measured again after a rebuild
            measure = self.sim.stable_time_step

            def counted(*args, **kwargs):
                self.eigen_checks += 1
                return measure(*args, **kwargs)

            self.sim.stable_time_step = counted

    return StepRunner


def simulate_case(out_path, t_end, factor, scale=1.0, overrides=None) -> dict:
    """Simulate the demo at ``factor`` x its eigenvalue bound (x ``scale``) to ``t_end`` [s]
    into ``out_path``; returns what the simulation itself tells (step, bound, wall time,
    status)."""
    import h5py

    from labquake.solver import load_scene
    from labquake.solver.integration.dynamics import TimeStepError

    opts = {"t_end": t_end, "output_interval": OUTPUT_INTERVAL,
            "history_interval": OUTPUT_INTERVAL, "time_step": 1e-12}  # fmt: skip
    opts.update(overrides or {})
    scene = load_scene("demo", **opts)
    t0 = time.perf_counter()
    runner = _step_runner_class()(scene, out_path, factor, scale)
    build = time.perf_counter() - t0
    sim = runner.sim
    info = {
        "dt": sim.dt,
        "bound": runner.run.step_bound,
        "gershgorin": sim.critical_time_step(),
        "factor": sim.dt / runner.run.step_bound,
        "n_grains": int(runner.model.n_grains),
        "build_s": build,
        "status": "complete",
    }
    t0 = time.perf_counter()
    try:
        runner.run_to(progress=False)
    except TimeStepError as exc:
        info["status"] = f"TimeStepError at t = {sim.time * 1e6:.2f} us: {exc}"
    info["wall_s"] = time.perf_counter() - t0
    info["simulated"] = sim.time
    info["steps"] = int(sim.steps)
    info["eigen_checks"] = runner.eigen_checks
    info["s_per_us"] = info["wall_s"] / (sim.time * 1e6)
    with h5py.File(out_path, "r+") as f:  # the step the run used, not the one asked for
        f.attrs["time_step"] = sim.dt
        f.attrs["time_step_requested"] = sim.dt
    return info


def match_shares(full, coarse, dt_coarse) -> tuple[float, float]:
    """Shares of the full-rate events (by number, and by seismic moment) that a coarse
    catalogue finds: an event is found when a coarse event overlaps it along the fault
    (``x_min``..``x_max``) and in time within one coarse sample (``t_start - dt_coarse``
    .. ``t_end + dt_coarse``).  Both NaN for an empty full catalogue."""
    if len(full) == 0:
        return math.nan, math.nan
    f0, f1 = full["t_start"].to_numpy(float), full["t_end"].to_numpy(float)
    fx0, fx1 = full["x_min"].to_numpy(float), full["x_max"].to_numpy(float)
    c0, c1 = coarse["t_start"].to_numpy(float), coarse["t_end"].to_numpy(float)
    cx0, cx1 = coarse["x_min"].to_numpy(float), coarse["x_max"].to_numpy(float)
    in_time = (c0[None, :] <= f1[:, None] + dt_coarse) & (c1[None, :] >= f0[:, None] - dt_coarse)
    in_space = (cx0[None, :] <= fx1[:, None]) & (cx1[None, :] >= fx0[:, None])
    found = np.any(in_time & in_space, axis=1)
    moment = full["moment"].to_numpy(float)
    return float(found.mean()), float(moment[found].sum() / moment.sum())


def catalogue_statistics(events) -> dict:
    """Number of events, largest event (by moment: Mw, largest slip [um], extent [mm]) and
    the median and mean stress drop [MPa] of a catalogue."""
    n = len(events)
    out = {"n_events": n}
    if n == 0:
        return out | dict.fromkeys(("mw_max", "slip_max_um", "extent_max_mm",
                                    "drop_median_mpa", "drop_mean_mpa"), math.nan)  # fmt: skip
    big = events.loc[events["moment"].idxmax()]
    drop = events["stress_drop"].to_numpy(float) * 1e-6
    drop = drop[np.isfinite(drop)]
    return out | {
        "mw_max": float(big["magnitude"]),
        "slip_max_um": float(big["slip_max"]) * 1e6,
        "extent_max_mm": float(big["extent"]) * 1e3,
        "drop_median_mpa": float(np.median(drop)) if drop.size else math.nan,
        "drop_mean_mpa": float(np.mean(drop)) if drop.size else math.nan,
        "drop_positive": float(np.mean(drop > 0)) if drop.size else math.nan,
    }


def first_slip(mu, eps, smooth=5, drop=0.1):
    """The first macroscopic slip of a friction record sampled at every station sample.

    The fault friction carries sample-to-sample ringing (about 0.014 on the demo), so it is
    smoothed by a centred running mean of ``smooth`` samples; the first slip is the first
    sample where the smoothed friction falls below ``1 - drop`` of its running maximum,
    once that maximum exceeds half the record's.  Returns the peak (the running maximum
    there), the axial strain at the onset of the drop (the last sample at or above the
    threshold: the drop is sharp where the peak is a noisy plateau) and the onset's index;
    without such a drop, the record's maximum, its strain and index.
    """
    mu, eps = np.asarray(mu, float), np.asarray(eps, float)
    if mu.size == 0:
        return math.nan, math.nan, -1
    h = smooth // 2
    padded = np.pad(mu, (h, smooth - 1 - h), mode="edge")
    sm = np.convolve(padded, np.ones(smooth) / smooth, mode="valid")
    top = np.maximum.accumulate(sm)
    below = np.flatnonzero((sm < (1 - drop) * top) & (top > 0.5 * sm.max()))
    if below.size == 0:
        i = int(np.argmax(sm))
        return float(sm[i]), float(eps[i]), i
    onset = int(below[0]) - 1
    return float(top[below[0]]), float(eps[onset]), onset


def run_statistics(run_file) -> dict:
    """The statistics of one run file, catalogued as ``labquake run`` does, plus the
    output-interval rows (the stations' record decimated by :data:`DECIMATIONS`).

    ``first_peak`` / ``first_peak_strain`` come from :func:`first_slip` on the history at
    every sample; ``demo_peak`` / ``demo_peak_strain`` and the stick-slip range from
    :func:`labquake.pipeline.friction_summary` on every tenth row, the rows the demo's
    history has (``friction_summary``'s 10 % drop test catches the ringing of the early,
    low friction when given every sample).
    """
    from labquake.catalog import DETECTION_DEFAULTS, detect_events
    from labquake.data_schema import open_run
    from labquake.stats import friction_summary

    run = open_run(run_file)
    history = open_run(run_file, group="history")
    threshold = 5.0 * float(run.attrs["loading_velocity"])
    loading = np.asarray(history["stage"].values) >= 1
    mu = np.asarray(history["friction_fault"].values, float)[loading]
    eps = np.asarray(history["axial_strain"].values, float)[loading]
    t_hist = np.asarray(history["time"].values, float)[loading]
    peak, strain, onset = first_slip(mu, eps)
    s1 = np.asarray(history["sigma1"].values, float)[loading]
    broken = np.asarray(history["broken_fraction"].values, float)[loading]
    since = t_hist - t_hist[0] if t_hist.size else t_hist
    early = (since >= EARLY[0]) & (since < EARLY[1])
    demo_peak, demo_strain, (lo, hi) = friction_summary(history.isel(time=slice(0, None, 10)))
    work = np.asarray(history["external_work"].values, float)
    resid = np.asarray(history["energy_residual"].values, float)
    out = {
        "first_peak": peak, "first_peak_strain": strain,
        "first_slip_time": float(t_hist[onset]) if onset >= 0 else math.nan,
        "demo_peak": demo_peak, "demo_peak_strain": demo_strain,
        "stick_lo": lo, "stick_hi": hi,
        "sigma1_early": float(s1[early].mean()) if early.any() else math.nan,
        "broken_early": float(broken[early][-1]) if early.any() else math.nan,
        "broken_fraction": float(history["broken_fraction"].values[-1]),
        "energy_residual": float(np.max(np.abs(resid)) / max(np.max(np.abs(work)), 1e-300)),
    }  # fmt: skip
    full = None
    out["decimated"] = {}
    for k in DECIMATIONS:
        ds = run.isel(time=slice(None, None, k)) if k > 1 else run
        dt_out = float(ds["time"][1] - ds["time"][0])
        window = max(1, round(DETECTION_DEFAULTS.stress_window / dt_out))
        t0 = time.perf_counter()
        events = detect_events(ds, threshold, stress_window=window)
        seconds = time.perf_counter() - t0
        if k == 1:
            full = events
            out.update(catalogue_statistics(events))
        share, share_m = match_shares(full, events, dt_out)
        out["decimated"][str(k)] = {
            "interval": dt_out, "n_events": len(events), "detect_s": seconds,
            "mw_max": float(events["magnitude"].max()) if len(events) else math.nan,
            "share": share, "moment_share": share_m,
        }  # fmt: skip
    run.close()
    history.close()
    return out


def run_case(name, out_dir, t_end, factor, scale=1.0, overrides=None) -> dict:
    """Simulate and catalogue one case; its JSON record is written to ``out_dir``."""
    run_file = Path(out_dir) / f"{name}.nc"
    info = simulate_case(run_file, t_end, factor, scale, overrides)
    info |= run_statistics(run_file)
    info |= {"name": name, "t_end": t_end, "scale": scale, "overrides": overrides or {}}
    (Path(out_dir) / f"{name}.json").write_text(json.dumps(info, indent=1))
    return info


def warm_up(out_dir) -> float:
    """Compile the kernels (numba caches them) on a 2 us run, so that no case's wall time
    includes compilation; returns its wall time [s]."""
    from labquake.solver import load_scene

    t0 = time.perf_counter()
    every = {"output_interval": OUTPUT_INTERVAL, "history_interval": OUTPUT_INTERVAL}
    scene = load_scene("demo", t_end=2e-6, isotropic_duration=1e-6, **every)
    runner = _step_runner_class()(scene, Path(out_dir) / "warm-up.nc", 0.8)
    runner.run_to(progress=False)
    run_statistics(Path(out_dir) / "warm-up.nc")
    return time.perf_counter() - t0


# -- the tables ---------------------------------------------------------------------------
def spread(records, key) -> float:
    """Range (max - min) of a statistic over some records (NaN where any is missing)."""
    vals = np.array([r.get(key, math.nan) for r in records], float)
    return float(np.ptp(vals)) if vals.size and np.all(np.isfinite(vals)) else math.nan


def tolerance_verdicts(record, reference, spreads, peak_tolerance=PEAK_TOLERANCE) -> dict:
    """Per statistic, whether ``record`` is within tolerance of ``reference``.

    The statistics up to the first slip (:data:`DETERMINISTIC`) must be within ``peak_tolerance``
    (relative) of the reference; each chaotic one (:data:`CHAOTIC`) must differ from it by
    no more than its run-to-run range in ``spreads``.  A statistic missing on either side,
    or without a spread, gives None."""
    out = {}
    for key in DETERMINISTIC:
        a, b = record.get(key, math.nan), reference.get(key, math.nan)
        ok = np.isfinite([a, b]).all()
        out[key] = bool(abs(a - b) <= peak_tolerance * abs(b)) if ok else None
    for key in CHAOTIC:
        a, b, s = record.get(key, math.nan), reference.get(key, math.nan), spreads.get(key)
        ok = s is not None and np.isfinite([a, b, s]).all()
        out[key] = bool(abs(a - b) <= s) if ok else None
    return out


def _median_record(records) -> dict:
    """Median of each numeric statistic over records (the realisations of one step)."""
    keys = [k for k, v in records[0].items() if isinstance(v, int | float)]
    return {k: float(np.median([r[k] for r in records])) for k in keys} | {
        "name": records[0]["name"], "status": records[0]["status"]}  # fmt: skip


def step_groups(records: dict, prefix: str = "step-") -> dict:
    """The time-step cases by step: ``"step-0.8"`` -> its realisations (``step-0.8``,
    ``step-0.8+``, ``step-0.8-`` where present), ordered by step (``prefix="split-"``: the
    split-damping cases, likewise)."""
    out = {}
    for name, r in records.items():
        if name.startswith(prefix):
            out.setdefault(name.rstrip("+-"), []).append(r)
    return dict(sorted(out.items(), key=lambda kv: kv[1][0]["factor"]))


def run_to_run_spreads(groups: dict) -> dict:
    """The run-to-run spread of each statistic: the largest range over the steps with three
    realisations or more (NaN without one)."""
    reps = [g for g in groups.values() if len(g) >= 3]
    out = {}
    for key in (*DETERMINISTIC, *CHAOTIC, "s_per_us"):
        vals = [spread(g, key) for g in reps]
        vals = [v for v in vals if np.isfinite(v)]
        out[key] = max(vals) if vals else math.nan
    return out


def _fmt(v, spec):
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def step_table(records: dict) -> str:
    """The speed-against-error table of the time step, as Markdown rows: every run, then
    for a repeated step the median of its realisations; the verdict on each step's median
    (or single run) against the reference's median, and the tolerances in the last row.
    The split-damping cases come after, judged likewise (the run-to-run spreads are the
    explicit steps' only)."""
    groups = step_groups(records)
    if REFERENCE not in groups:
        return f"(no reference run: the half-step case {REFERENCE} is missing)"
    ref = _median_record(groups[REFERENCE])
    spreads = run_to_run_spreads(groups)
    cols = ("case", "dt [ns]", "dt / eigen bound", "wall [s/us]", "speed vs ref",
            "σ1 5-15 us into loading [MPa] (err)", "broken 15 us into loading % (err)",
            "first peak (err)", "strain at first slip % (err)", "stick-slip 10-90 %", "events",
            "largest Mw", "slip [um]", "extent [mm]", "drop median / mean [MPa]", "broken %",
            "energy residual", "within tolerance")  # fmt: skip
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]

    def row(r, label, judge):
        judged = ""
        if judge:
            verdict = tolerance_verdicts(r, ref, spreads)
            fails = [k for k, v in verdict.items() if v is False]
            unknown = [k for k, v in verdict.items() if v is None]
            judged = "yes" if not fails else "no: " + ", ".join(fails)
            if set(CHAOTIC) <= set(unknown):
                judged += " (after the first slip not judged: no repeated step)"
            elif unknown:
                judged += f" (not judged: {', '.join(unknown)})"
        if r["status"] != "complete":
            judged = r["status"].split(":")[0]  # e.g. "TimeStepError at t = 12.3 us"
        err = lambda k: 100 * (r[k] / ref[k] - 1)  # noqa: E731
        return "| " + " | ".join([
            label, _fmt(r["dt"] * 1e9, ".4g"), _fmt(r["factor"], ".3f"),
            _fmt(r["s_per_us"], ".3f"), _fmt(ref["s_per_us"] / r["s_per_us"], ".2f"),
            f"{_fmt(1e-6 * r['sigma1_early'], '.2f')} ({_fmt(err('sigma1_early'), '+.2f')} %)",
            f"{_fmt(100 * r['broken_early'], '.2f')} ({_fmt(err('broken_early'), '+.2f')} %)",
            f"{_fmt(r['first_peak'], '.4f')} ({_fmt(err('first_peak'), '+.1f')} %)",
            f"{_fmt(100 * r['first_peak_strain'], '.3f')} "
            f"({_fmt(err('first_peak_strain'), '+.1f')} %)",
            f"{_fmt(r['stick_lo'], '.3f')}–{_fmt(r['stick_hi'], '.3f')}",
            _fmt(r["n_events"], ".0f"), _fmt(r["mw_max"], ".2f"), _fmt(r["slip_max_um"], ".2f"),
            _fmt(r["extent_max_mm"], ".2f"),
            f"{_fmt(r['drop_median_mpa'], '.2f')} / {_fmt(r['drop_mean_mpa'], '.2f')}",
            _fmt(100 * r["broken_fraction"], ".1f"), _fmt(r["energy_residual"], ".1e"), judged,
        ]) + " |"  # fmt: skip

    for name, group in {**groups, **step_groups(records, "split-")}.items():
        for r in group:
            lines.append(row(r, r["name"], judge=len(group) == 1 and name != REFERENCE))
        if len(group) > 1:
            label = f"**{name}: median of {len(group)}**"
            lines.append(row(_median_record(group), label, judge=name != REFERENCE))
    sp = spreads
    lines.append(
        "| tolerance: 2 % up to the first slip; the run-to-run range (largest over the "
        "repeated steps) after it | | | "
        f"{_fmt(sp['s_per_us'], '.3f')} | | "
        f"2 % (range {_fmt(1e-6 * sp['sigma1_early'], '.2f')}) | "
        f"2 % (range {_fmt(100 * sp['broken_early'], '.2f')}) | "
        f"2 % (range {_fmt(sp['first_peak'], '.4f')}) | "
        f"2 % (range {_fmt(100 * sp['first_peak_strain'], '.3f')}) | "
        f"{_fmt(sp['stick_lo'], '.3f')} / {_fmt(sp['stick_hi'], '.3f')} | "
        f"{_fmt(sp['n_events'], '.0f')} | {_fmt(sp['mw_max'], '.2f')} | "
        f"{_fmt(sp['slip_max_um'], '.2f')} | {_fmt(sp['extent_max_mm'], '.2f')} | "
        f"{_fmt(sp['drop_median_mpa'], '.2f')} / {_fmt(sp['drop_mean_mpa'], '.2f')} | "
        f"{_fmt(100 * sp['broken_fraction'], '.1f')} | | |"
    )
    return "\n".join(lines)


def output_table(records: dict) -> str:
    """Output-interval rows: detection on the stations' record decimated by k, against
    the full rate of the same run, for the realisations of the reference and default steps:
    medians over them (ranges in brackets)."""
    groups = step_groups(records)
    cols = ("step", "interval [ns]", "events", "largest Mw", "events found", "moment found",
            "detect [ms]")  # fmt: skip
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for name in (REFERENCE, DEFAULT):
        group = groups.get(name, [])
        if not group:
            continue
        for k in map(str, DECIMATIONS):
            d = [r["decimated"][k] for r in group]

            def med(key, scale=1.0, spec=".0f", d=d):
                v = scale * np.array([x[key] for x in d], float)
                text = _fmt(float(np.median(v)), spec)
                return text + (f" ({_fmt(v.min(), spec)}–{_fmt(v.max(), spec)})" if v.size > 1
                               else "")  # fmt: skip

            lines.append("| " + " | ".join([
                f"{name} ({len(group)} run{'s' * (len(group) > 1)}), every {k}",
                _fmt(d[0]["interval"] * 1e9, ".0f"),
                med("n_events"), med("mw_max", spec=".2f"), med("share", 100) + " %",
                med("moment_share", 100) + " %", med("detect_s", 1e3),
            ]) + " |")  # fmt: skip
    return "\n".join(lines)


def grain_table(records: dict) -> str:
    """Grain-size rows: 40 (reference), 50 (``step-0.8``) and 70 um grains."""
    rows = [(40, "grain-40"), (50, DEFAULT), (70, "grain-70")]
    rows = [(d, records[n]) for d, n in rows if n in records]
    if not rows:
        return "(no grain-size runs)"
    ref = rows[0][1]
    cols = ("grain [um]", "grains", "dt [ns]", "wall [s/us]", "speed vs finest", "first peak",
            "strain at first slip %", "stick-slip 10-90 %", "events", "largest Mw",
            "drop median [MPa]", "broken %")  # fmt: skip
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for d, r in rows:
        lines.append("| " + " | ".join([
            str(d), str(r["n_grains"]), _fmt(r["dt"] * 1e9, ".4g"), _fmt(r["s_per_us"], ".3f"),
            _fmt(ref["s_per_us"] / r["s_per_us"], ".2f"), _fmt(r["first_peak"], ".4f"),
            _fmt(100 * r["first_peak_strain"], ".3f"),
            f"{_fmt(r['stick_lo'], '.3f')}–{_fmt(r['stick_hi'], '.3f')}",
            _fmt(r["n_events"], ".0f"), _fmt(r["mw_max"], ".2f"),
            _fmt(r["drop_median_mpa"], ".2f"), _fmt(100 * r["broken_fraction"], ".1f"),
        ]) + " |")  # fmt: skip
    return "\n".join(lines)


def load_records(out_dir) -> dict:
    """The case records (JSON) in ``out_dir``, by case name."""
    return {p.stem: json.loads(p.read_text()) for p in sorted(Path(out_dir).glob("*.json"))}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true", help="3 steps to 90 us (minutes)")
    default_out = Path(tempfile.gettempdir()) / "labquake-bench-time-step"
    parser.add_argument("--out", type=Path, default=default_out)
    parser.add_argument("--only", nargs="*", help="run only these cases")
    parser.add_argument("--fresh", action="store_true", help="run cases already recorded")
    parser.add_argument("--report", action="store_true", help="print the tables, run nothing")
    parser.add_argument("--restat", action="store_true",
                        help="recompute the statistics from the kept run files")  # fmt: skip
    args = parser.parse_args(argv)
    out = args.out / ("quick" if args.quick else "full")
    out.mkdir(parents=True, exist_ok=True)
    t_end = 90e-6 if args.quick else 145e-6
    if not args.report:
        todo = {n: kw for n, kw in cases(args.quick).items()
                if (not args.only or n in args.only)
                and (args.fresh or not (out / f"{n}.json").exists())}  # fmt: skip
        if todo:
            print(f"warm-up (compiling): {warm_up(out):.0f} s", flush=True)
        for name, kw in todo.items():
            r = run_case(name, out, t_end, **kw)
            print(f"{name}: dt {r['dt'] * 1e9:.4g} ns ({r['factor']:.3f} x bound), "
                  f"{r['wall_s']:.0f} s, {r['status'][:60]}, peak {r['first_peak']:.4f}, "
                  f"{r['n_events']} events", flush=True)  # fmt: skip
    if args.restat:
        for path in sorted(out.glob("*.json")):
            rec = json.loads(path.read_text())
            rec |= run_statistics(out / f"{path.stem}.nc")
            path.write_text(json.dumps(rec, indent=1))
    records = load_records(out)
    records.pop("warm-up", None)
    import labquake

    machine = f"{platform.processor() or platform.machine()}, python {sys.version.split()[0]}"
    print(f"\n## Time step of the demo (t_end {t_end * 1e6:g} us; {machine}; "
          f"{labquake.__file__})\n")  # fmt: skip
    print(step_table(records))
    print("\n## Output interval (detection on the decimated record of the same run)\n")
    print(output_table(records))
    print("\n## Grain size (0.8 x each one's bound)\n")
    print(grain_table(records))
    return 0


if __name__ == "__main__":
    sys.exit(main())
