"""The default pipeline behind ``labquake run``.

Until the simulated demo stick-slips (docs/fault.md), the embedded default scene is
a bundled synthetic rupture sequence (:func:`labquake.catalog.synthetic.gr_sequence` with
fixed parameters and seed): it is rendered to a run file, read back, catalogued, and the
catalogue is compared with the ground truth.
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


def run_default(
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
    clock = time.perf_counter()

    def lap(name):
        nonlocal clock
        now = time.perf_counter()
        seconds[name] = now - clock
        clock = now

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
        lines += [
            f"Mw range             {ev['magnitude'].min():8.2f} .. {ev['magnitude'].max():.2f}",
            f"total moment         {ev['moment'].sum():12.4g} N m",
            f"median duration      {1e6 * ev['duration'].median():10.3f} us",
            f"median stress drop   {1e-6 * ev['stress_drop'].median():10.3f} MPa",
            "",
            "largest events:",
            "  id    t_hypo[us]  x_hypo[mm]  extent[mm]     Mw   slip_max[um]  v_r[m/s]",
        ]
        for r in ev.nlargest(5, "moment").itertuples():
            lines.append(
                f"  {r.event_id:<4d} {1e6 * r.t_hypo:11.3f} {1e3 * r.x_hypo:11.3f} "
                f"{1e3 * r.extent:11.3f} {r.magnitude:7.2f} {1e6 * r.slip_max:13.4f} "
                f"{r.rupture_velocity:9.0f}"
            )
    lines += ["", "timings [s]: " + ", ".join(f"{k} {v:.2f}" for k, v in summary.seconds.items())]
    return "\n".join(lines)


__all__ = ["DEFAULT_SCENE", "RunSummary", "format_summary", "run_default"]
