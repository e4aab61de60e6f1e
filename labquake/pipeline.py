"""The pipelines behind ``labquake run``.

:func:`run_demo` (the default) simulates the embedded ``demo`` scene (a reduced sawcut on
the solver's full code path, docs/fault.md), then detects, measures and clusters its slip
events, writes the catalogue (CSV and QuakeML), its statistics and figures, and returns a
summary; :func:`resume_demo` (``labquake run --resume``) goes on with an interrupted one.
:func:`run_default` (``labquake run --synthetic``) renders a bundled synthetic
rupture sequence (:func:`labquake.catalog.synthetic.gr_sequence` with fixed parameters
and seed) instead, catalogues it and compares the catalogue with its ground truth.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_SCENE = {
    "n_mainshocks": 40,
    "b": 1.0,
    "n_stations": 200,
    "length": 6e-3,
    "dt": 1e-7,
    "mainshock_interval": 600e-6,
    "productivity": 1.0,
    "aftershock_window": 50e-6,
    "seed": 20201,
}


def _stopwatch(seconds: dict):
    """``lap(name)`` stores in ``seconds[name]`` the wall time since the previous lap."""
    clock = [time.perf_counter()]

    def lap(name):
        now = time.perf_counter()
        seconds[name] = now - clock[0]
        clock[0] = now

    return lap


@dataclass
class RunSummary:
    """What ``labquake run`` produced."""

    run_file: Path
    catalogue: Path
    quakeml: Path
    figures: list
    n_events: int
    n_true: int
    recall: float
    precision: float
    n_families: int
    family_accuracy: float
    b: float
    b_std: float
    mc: float
    seconds: dict


# what the pipelines write into their folder (refused there without overwrite, removed
# first with it, so that no figure or catalogue of an earlier run stays beside a new one)
# (and the temporary files a killed writer of them left, NAME.<pid>-<hex>.partial: not those
# of a writer still running, nor another command's)
_NAMES = ("run.nc", "run.checkpoint.h5", "events.csv", "events.xml", "truth.csv", "friction.png",
          "slip_rate_spacetime.png", "damage_map.png", "damage_profile.png",
          "frequency_magnitude.png")  # fmt: skip
OUTPUTS = (*_NAMES, "run.nc.partial", *(f"{name}.*.partial" for name in _NAMES))


def _guarded(out_dir, overwrite, body):
    """``body()`` with the folder locked and the earlier outputs refused or removed."""
    from ._folders import folder_lock, refuse_outputs

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is a file; expected a folder (or a new name)")
    out.mkdir(parents=True, exist_ok=True)
    with folder_lock(out, "labquake run"):
        refuse_outputs(out, OUTPUTS, overwrite)
        return body()


def run_default(out_dir="labquake-run", threshold=0.05, seed=None, figures=True, progress=True,
                overwrite=False) -> RunSummary:  # fmt: skip
    """The synthetic pipeline (``labquake run --synthetic``): the outputs of
    :func:`_run_default` in a locked folder, where an earlier run's are not replaced without
    ``overwrite`` (``FileExistsError``)."""
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold is {threshold!r} m/s; expected a positive slip rate")
    return _guarded(out_dir, overwrite,
                    lambda: _run_default(out_dir, threshold, seed, figures, progress))  # fmt: skip


def _run_default(
    out_dir="labquake-run", threshold=0.05, seed=None, figures=True, progress=True
) -> RunSummary:
    """The default pipeline: synthesize, write the run file, detect, cluster, export, analyse.

    Parameters
    ----------
    out_dir : path
        Output folder (created): ``run.nc`` (run file), ``events.csv`` (catalogue with
        families), ``events.xml`` (QuakeML), ``truth.csv`` (ground truth) and, with
        ``figures``, PNG figures.
    threshold : float
        Detection threshold on slip rate [m/s].
    seed : int, optional
        Override the scene's seed.
    """
    from labquake.catalog import cluster_events, detect_events, synthetic, write_quakeml
    from labquake.catalog.sequences import assignment_accuracy
    from labquake.data_schema import open_run, write_catalog, write_run
    from labquake.stats import b_value, bin_magnitudes, mc_maxc

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is a file; expected a folder (or a new name)")
    if not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold is {threshold!r} m/s; expected a positive slip rate")
    out.mkdir(parents=True, exist_ok=True)
    scene = dict(DEFAULT_SCENE)
    if seed is not None:
        scene["seed"] = int(seed)
    seconds = {}
    lap = _stopwatch(seconds)

    ds, truth = synthetic.gr_sequence(**scene, dtype=np.float32)
    ds.attrs["config"] = "\n".join(f"{k} = {v!r}" for k, v in scene.items())
    lap("synthesize")
    run_file = out / "run.nc"
    write_run(ds, run_file)
    del ds  # from here on everything is read back from the file, as a user would
    lap("write")
    run = open_run(run_file)
    show = progress and sys.stderr.isatty()
    events = detect_events(run, threshold, block_rows=1 << 15, progress=show)
    lap("detect")
    events = cluster_events(events)
    lap("cluster")
    catalogue = write_catalog(events, out / "events.csv")
    quakeml = write_quakeml(events, out / "events.xml", attrs=dict(run.attrs))
    write_catalog(truth, out / "truth.csv")
    lap("export")
    dt = float(run["time"][1] - run["time"][0])
    dx = float(run["x"][1] - run["x"][0])
    pairs, recall, precision = synthetic.match_events(
        events, truth, time_tolerance=2 * dt, distance_tolerance=2 * dx
    )
    accuracy = np.nan
    if recall == precision == 1.0:
        found = events.iloc[pairs[:, 1]].reset_index(drop=True)
        true = truth.iloc[pairs[:, 0]].reset_index(drop=True)
        accuracy = assignment_accuracy(found, true.rename(columns={"family": "family_id"}))
    delta_m = 0.1
    mags = bin_magnitudes(events["magnitude"].to_numpy(), delta_m)
    mc = mc_maxc(mags, delta_m)
    bv = b_value(mags, mc, delta_m)
    lap("statistics")
    paths = []
    if figures:
        import matplotlib

        matplotlib.use("Agg")
        from labquake.stats.plots import plot_frequency_magnitude, plot_slip_rate_spacetime

        for name, fig in (
            ("frequency_magnitude", plot_frequency_magnitude(mags, delta_m, mc=mc)),
            ("slip_rate_spacetime", plot_slip_rate_spacetime(run, events)),
        ):
            paths.append(out / f"{name}.png")
            fig.savefig(paths[-1], dpi=110)
        lap("figures")
    run.close()
    n_fam = int(np.sum(events["role"] == "mainshock"))
    return RunSummary(
        run_file, catalogue, quakeml, paths, len(events), len(truth), recall, precision,
        n_fam, accuracy, bv.b, bv.std, mc, seconds,
    )  # fmt: skip


def format_summary(summary: RunSummary, events=None) -> str:
    """A plain-text summary table of a run."""
    from labquake.data_schema import read_catalog

    ev = read_catalog(summary.catalogue) if events is None else events
    lines = [
        f"run file   {summary.run_file}",
        f"catalogue  {summary.catalogue}  (QuakeML: {summary.quakeml})",
        *(f"figure     {p}" for p in summary.figures),
        "",
        f"events detected      {summary.n_events:8d}   (true: {summary.n_true})",
        f"recall / precision   {summary.recall:8.3f} / {summary.precision:.3f}",
        f"families             {summary.n_families:8d}   "
        f"(roles and families right for {100 * summary.family_accuracy:.1f} % of events)",
        f"b-value              {summary.b:8.3f} ± {summary.b_std:.3f}   (Mc {summary.mc:.2f}, "
        "true b = 1)",
    ]
    if len(ev):
        from labquake.catalog import describe_flags

        lines += [
            f"flagged              {describe_flags(ev).removeprefix('flagged: ')}",
            *(["                     (the truth's E_R is 0: linear weakening radiates "
               "nothing, and the estimates scatter about it)"]
              if (ev["energy_radiated"] < 0).any() else []),
            f"Mw range             {ev['magnitude'].min():8.2f} .. {ev['magnitude'].max():.2f}",
            f"total moment         {ev['moment'].sum():12.4g} N m",
            f"median duration      {1e6 * ev['duration'].median():10.3f} us",
            f"median stress drop   {1e-6 * ev['stress_drop'].median():10.3f} MPa",
            "",
            "largest events:",
            "  id    t_hypo[us]  x_hypo[mm]  extent[mm]     Mw   slip_max[um]  "
            "v_r[m/s] (95 %)",
        ]
        for r in ev.nlargest(5, "moment").itertuples():
            lines.append(
                f"  {r.event_id:<4d} {1e6 * r.t_hypo:11.3f} {1e3 * r.x_hypo:11.3f} "
                f"{1e3 * r.extent:11.3f} {r.magnitude:7.2f} {1e6 * r.slip_max:13.4f}  "
                f"{_velocity_text(r)}"
            )
    lines += ["", "timings [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in summary.seconds.items())]
    return "\n".join(lines)


@dataclass
class DemoSummary:
    """What ``labquake run`` produced on the simulated demo."""

    run_file: Path
    catalogue: Path
    quakeml: Path
    figures: list
    scene: dict
    threshold: float
    n_events: int
    n_families: int
    magnitude_range: tuple
    detection_rule: str
    stick_slip: dict
    b: float
    b_std: float
    mc: float
    first_peak: float
    first_peak_strain: float
    stick_slip_range: tuple
    damage_thickness: float
    broken_fraction: float
    final_strain: float
    simulated: float
    seconds: dict
    b_reason: str = ""  # why there is no b-value (NaN), e.g. too few events


def _velocity_text(row) -> str:
    """An event's rupture velocity with its 95 % interval for a summary table: "3658
    (3460-3879)", "unresolved, > 3950" (a lower bound only), "unresolved" (none), "-" (no
    fit: fewer than 3 stations), from a row of a catalogue (which may lack the bounds)."""
    vr = getattr(row, "rupture_velocity", np.nan)
    lo = getattr(row, "rupture_velocity_min", np.nan)
    hi = getattr(row, "rupture_velocity_max", np.nan)
    if np.isfinite(vr):
        bounded = np.isfinite(lo) and np.isfinite(hi)
        return f"{vr:.0f} ({lo:.0f}-{hi:.0f})" if bounded else f"{vr:.0f}"
    unresolved = getattr(row, "rupture_velocity_unresolved", False)
    if isinstance(unresolved, bool | np.bool_) and unresolved:  # (NaN: a joined catalogue)
        return f"unresolved, > {lo:.0f}" if np.isfinite(lo) else "unresolved"
    return "-"


def _families_clause(n_families: int, events) -> str:
    """"3 families with a mainshock, 4 isolated events": a family of one is an isolated
    event (its own ``family_id``, no mainshock), so both are counted."""
    if "role" not in events:
        return "no families formed"
    isolated = int((events["role"] == "isolated").sum())
    word = "family" if n_families == 1 else "families"
    return (f"{n_families} {word} with a mainshock, {isolated} isolated "
            f"event{'' if isolated == 1 else 's'}")


def run_demo(out_dir="labquake-run", threshold=None, seed=None, t_end=None, figures=True,
             progress=True, overrides=None, overwrite=False) -> DemoSummary:  # fmt: skip
    """Simulate the ``demo`` scene and catalogue its fault (:func:`_run_demo`), in a locked
    folder where an earlier run's outputs are not replaced without ``overwrite``
    (``FileExistsError`` naming them, and how to resume a stopped run)."""
    from labquake.solver import load_scene

    if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold is {threshold!r} m/s; expected a positive slip rate")
    opts = dict(overrides or {})
    if t_end is not None:
        opts["t_end"] = float(t_end)
    if seed is not None:
        opts["seed"] = int(seed)
    load_scene("demo", **opts)  # every override checked before the folder is touched
    return _guarded(out_dir, overwrite, lambda: _run_demo(
        out_dir, threshold, seed, t_end, figures, progress, overrides))  # fmt: skip


def resume_demo(out_dir="labquake-run", threshold=None, figures=True,
                progress=True) -> DemoSummary:  # fmt: skip
    """Go on with an interrupted ``labquake run`` in ``out_dir``: continue its run file
    from the checkpoint beside it (a run stopped, failed or killed), or take it as it is
    where it is complete, then catalogue it and draw its figures as :func:`run_demo` does,
    replacing any catalogue or figure of the interrupted job.  Its scene is the run
    file's own (``config``): a run of another scene than the demo is refused, naming
    ``labquake simulate --resume``, which continues any."""
    from ._folders import _run_status, folder_lock

    if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold is {threshold!r} m/s; expected a positive slip rate")
    out = Path(out_dir)
    run_file = out / "run.nc"
    if not run_file.is_file():
        raise FileNotFoundError(f"{str(out)!r} holds no run file run.nc: nothing to resume "
                                "(`labquake run -o DIR` starts one)")  # fmt: skip
    with folder_lock(out, "labquake run"):
        status = _run_status(run_file)
        if status == "unreadable":
            raise ValueError(f"{str(run_file)!r} cannot be read as HDF5: it is damaged or "
                             "not a run file; nothing to resume (--overwrite starts "
                             "again)")  # fmt: skip
        scene = _demo_scene_of(run_file)
        checkpoint = run_file.with_name(run_file.stem + ".checkpoint.h5")
        if status != "complete" and not checkpoint.is_file():
            raise FileNotFoundError(
                f"{str(run_file)!r} (status {status!r}) has no checkpoint beside it "
                f"({checkpoint.name}): nothing to resume from; --overwrite starts again")
        return _run_demo(out_dir, threshold, figures=figures, progress=progress,
                         resume_scene=scene)  # fmt: skip


def _remove_catalogue_outputs(out: Path) -> None:
    """The catalogue and figures an interrupted job left in ``out``, and their killed
    writers' temporary files (not the run file's, nor a live writer's)."""
    from ._paths import partial_in_use

    for name in _NAMES[2:]:
        for p in (out / name, *out.glob(f"{name}.*.partial")):
            if p.is_file() and not (p.suffix == ".partial" and partial_in_use(p)):
                p.unlink()


def _demo_scene_of(run_file: Path):
    """The demo scene a run file was simulated from (its ``config``), or ValueError."""
    import h5py

    from labquake.solver.scenes import scene_from_toml

    with h5py.File(run_file, "r") as f:
        config = f.attrs.get("config")
        source = f.attrs.get("source", "")
    source = source.decode() if isinstance(source, bytes) else str(source)
    if source == "labquake.catalog.synthetic":
        raise ValueError(f"{str(run_file)!r} is a synthetic sequence (`labquake run "
                         "--synthetic`), written whole: nothing to resume; `labquake run "
                         "--synthetic --overwrite` makes it again")  # fmt: skip
    if config is None:
        raise ValueError(f"{str(run_file)!r} has no 'config' attribute: not a run file that "
                         "labquake wrote; nothing to resume")  # fmt: skip
    config = config.decode() if isinstance(config, bytes) else str(config)
    scene = scene_from_toml(config, where=f"config of {str(run_file)!r}")
    if getattr(scene, "name", None) != "demo":
        raise ValueError(
            f"{str(run_file)!r} is a run of scene {getattr(scene, 'name', '?')!r}, not the "
            f"demo that `labquake run` catalogues; `labquake simulate --resume {run_file}` "
            "continues it")
    return scene


def _run_demo(out_dir="labquake-run", threshold=None, seed=None, t_end=None, figures=True,
              progress=True, overrides=None, resume_scene=None) -> DemoSummary:  # fmt: skip
    """Simulate the ``demo`` scene and catalogue its fault.

    Parameters
    ----------
    out_dir : path
        Output folder (created): ``run.nc`` (run file, with its checkpoint beside it),
        ``events.csv`` (catalogue with families), ``events.xml`` (QuakeML) and, with
        ``figures``, PNG figures (friction, slip rate in space and time, damage map and
        damage profile, frequency–magnitude).
    threshold : float, optional
        Detection threshold on slip rate [m/s]; default the larger of 5 times the loading
        velocity and the noise floor plus 6 σ (:func:`labquake.catalog.catalogue_run`).
    seed, t_end : optional
        Scene overrides (``t_end`` [s] shortens the run).
    overrides : dict, optional
        Further scene overrides.
    resume_scene : scene, optional
        The scene of the run file already in ``out_dir``: it is resumed from its
        checkpoint (or taken as it is where complete), not simulated anew.
    """
    from labquake.catalog import catalogue_run, write_quakeml
    from labquake.data_schema import open_run, write_catalog
    from labquake.solver import load_scene, resume, simulate
    from labquake.stats import (
        DELTA_M,
        bin_magnitudes,
        catalogue_b_value,
        damage_thickness,
        friction_summary,
        stick_slip,
    )

    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is a file; expected a folder (or a new name)")
    if threshold is not None and not (np.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold is {threshold!r} m/s; expected a positive slip rate")
    opts = dict(overrides or {})
    if seed is not None:
        opts["seed"] = int(seed)
    if t_end is not None:
        opts["t_end"] = float(t_end)
    seconds = {}
    lap = _stopwatch(seconds)
    if resume_scene is not None:
        scene = resume_scene
        run_file = out / "run.nc"
        from ._folders import _run_status

        if _run_status(run_file) != "complete":
            resume(run_file, progress=progress)
        lap("resume")
        _remove_catalogue_outputs(out)  # (only once the run file is whole)
    else:
        scene = load_scene("demo", **opts)  # checks every override before any work
        out.mkdir(parents=True, exist_ok=True)
        run_file = simulate(scene, out / "run.nc", progress=progress, overwrite=True)
        lap("simulate")
    run = open_run(run_file)
    history = open_run(run_file, group="history")
    # the one catalogue step (labquake.catalog.catalogue): the loading stage, thresholds
    # from the loading velocity and the noise floor, events of >= 3 samples and stations,
    # stress drops over 2 us each side, families
    events = catalogue_run(run, history, threshold=threshold)
    threshold = float(events.attrs["threshold"])
    lap("detect and cluster")
    catalogue = write_catalog(events, out / "events.csv")
    quakeml = write_quakeml(events, out / "events.xml", attrs=dict(run.attrs))
    lap("export")
    delta_m = DELTA_M
    mags = np.asarray(events["magnitude"], float) if len(events) else np.zeros(0)
    headline = catalogue_b_value(mags)
    b, b_std, mc = headline.b, headline.std, headline.mc
    peak, peak_strain, stick = friction_summary(history)
    measures = stick_slip(run, history, events)
    interface = open_run(run_file, group="interface")
    prof = interface["damage_profile"].transpose("snapshot", "z").values
    t_d = float(damage_thickness(prof[-1:], interface["z"].values)[0])
    lap("statistics")
    paths = []
    if figures:
        import matplotlib

        matplotlib.use("Agg")
        from labquake.stats import plots

        grains = open_run(run_file, group="grains")
        n_snap = grains.sizes["snapshot"]
        shown = sorted({0, n_snap // 2, n_snap - 1})
        figs = [
            ("friction", plots.plot_friction_history(history, events)),
            ("slip_rate_spacetime", plots.plot_slip_rate_spacetime(run, events)),
            ("damage_map", plots.plot_damage_map(grains, shown)),
            ("damage_profile", plots.plot_damage_profiles(interface)),
        ]
        if np.isfinite(mc):
            figs.append(("frequency_magnitude", plots.plot_frequency_magnitude(
                bin_magnitudes(mags, delta_m), delta_m, mc=mc)))  # fmt: skip
        for name, fig in figs:
            paths.append(out / f"{name}.png")
            fig.savefig(paths[-1], dpi=110)
        lap("figures")
    roles = events["role"] if "role" in events else []
    summary = DemoSummary(
        run_file=Path(run_file), catalogue=catalogue, quakeml=quakeml, figures=paths,
        scene={k: getattr(scene, k) for k in ("width", "height", "grain_size", "sigma3",
                                               "plate_velocity", "apparatus_stiffness",
                                               "t_end")},
        threshold=threshold, n_events=len(events),
        detection_rule=str(events.attrs.get("detection_rule", "")),
        stick_slip={**measures.as_dict(), "large_events": measures.large_events},
        n_families=int(np.sum(np.asarray(roles) == "mainshock")),
        magnitude_range=(float(mags.min()), float(mags.max())) if mags.size else (np.nan,) * 2,
        b=b, b_std=b_std, mc=mc, first_peak=peak, first_peak_strain=peak_strain,
        stick_slip_range=stick, damage_thickness=t_d,
        broken_fraction=float(history["broken_fraction"].values[-1]),
        final_strain=float(history["axial_strain"].values[-1]),
        simulated=float(history["time"].values[-1]), seconds=seconds,
        b_reason=headline.reason,
    )  # fmt: skip
    run.close()
    return summary


def format_demo_summary(summary: DemoSummary) -> str:
    """A plain-text summary of a simulated demo run."""
    from labquake.data_schema import read_catalog

    ev = read_catalog(summary.catalogue)
    sc = summary.scene
    lo, hi = summary.stick_slip_range
    lines = [
        f"run file   {summary.run_file}",
        f"catalogue  {summary.catalogue}  (QuakeML: {summary.quakeml})",
        *(f"figure     {p}" for p in summary.figures),
        "",
        f"scene      demo: {1e3 * sc['width']:g} x {1e3 * sc['height']:g} mm sawcut, "
        f"grains {1e6 * sc['grain_size']:g} um, sigma3 {1e-6 * sc['sigma3']:g} MPa, "
        f"plate {sc['plate_velocity']:g} m/s, {1e6 * summary.simulated:.1f} us simulated",
        f"friction   first peak {summary.first_peak:.3f} at axial strain "
        f"{100 * summary.first_peak_strain:.2f} %, then {lo:.3f}-{hi:.3f} (10-90 %)",
        f"damage     {100 * summary.broken_fraction:.1f} % of the bonds broken, "
        f"damage thickness T_D {1e6 * summary.damage_thickness:.0f} um, "
        f"axial strain {100 * summary.final_strain:.2f} %",
        f"events     {summary.n_events} above {summary.threshold:.3g} m/s "
        f"({summary.detection_rule}; loading stage, >= 3 samples and 3 stations), "
        f"{_families_clause(summary.n_families, ev)}",
    ]
    if len(ev):
        from labquake.catalog import describe_flags

        flags = describe_flags(ev, ev.attrs.get("detection_start"))
        lines.append(f"flagged    {flags.removeprefix('flagged: ')}")
    ss = summary.stick_slip
    if ss:
        lines.append(
            f"stick-slip locked {100 * ss['locked_fraction']:.1f} % of the station-time "
            f"between events (< 0.1 V_load), {100 * ss['creep_share']:.1f} % of the slip "
            f"as creep, {ss['n_large_events']} events over >= 90 % of the fault, "
            f"{ss['n_above_cp']} rupture fronts above c_P (95 % confidence)"
        )
        for e in ss["large_events"]:
            lines.append(
                f"           event {e['event_id']} at {1e6 * e['t_hypo']:.2f} us: sigma1 drop "
                f"{1e-6 * e['sigma1_drop']:.2f} MPa (tau {1e-6 * e['tau_drop_history']:.2f} "
                f"MPa on the plane), catalogue stress drop "
                f"{1e-6 * e['stress_drop_catalogue']:.2f} MPa"
            )
    if summary.n_events:
        m0, m1 = summary.magnitude_range
        lines.append(f"Mw range   {m0:.2f} .. {m1:.2f}")
    if np.isfinite(summary.b):
        lines.append(f"b-value    {summary.b:.3f} ± {summary.b_std:.3f}   (Mc {summary.mc:.2f})")
    elif summary.b_reason:
        lines.append(f"b-value    none: {summary.b_reason}")
    if len(ev):
        lines += [
            "",
            "largest events:",
            "  id    t_hypo[us]  x_hypo[mm]  extent[mm]     Mw   slip_max[um]  "
            "peak rate[m/s]  stress drop[MPa]  v_r[m/s] (95 %)",
        ]
        for r in ev.nlargest(5, "moment").itertuples():
            lines.append(
                f"  {r.event_id:<4d} {1e6 * r.t_hypo:11.3f} {1e3 * r.x_hypo:11.3f} "
                f"{1e3 * r.extent:11.3f} {r.magnitude:7.2f} {1e6 * r.slip_max:13.4f} "
                f"{r.peak_slip_rate:15.2f} {1e-6 * r.stress_drop:17.2f}  {_velocity_text(r)}"
            )
    lines += ["", "timings [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in summary.seconds.items())]
    return "\n".join(lines)


__all__ = [
    "DEFAULT_SCENE", "DemoSummary", "RunSummary", "format_demo_summary", "format_summary",
    "resume_demo", "run_default", "run_demo",
]  # fmt: skip
