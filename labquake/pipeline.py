"""The default pipeline behind ``labquake run``.

Until the lab-earthquake solver scene exists (ROADMAP part 1), the embedded default scene is
a bundled synthetic rupture sequence (:func:`labquake.catalog.synthetic.gr_sequence` with
fixed parameters and seed): it is rendered to a run file, read back, catalogued, and the
catalogue is compared with the ground truth.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

DEFAULT_SCENE = {
    "n_mainshocks": 25,
    "b": 1.0,
    "n_stations": 200,
    "length": 6e-3,
    "dt": 1e-7,
    "seed": 20201,
}


@dataclass
class RunSummary:
    """What ``labquake run`` produced."""

    run_file: Path
    catalogue: Path
    n_events: int
    n_true: int
    recall: float
    precision: float
    seconds: dict


def run_default(out_dir="labquake-run", threshold=0.05, seed=None, progress=True) -> RunSummary:
    """Render the default scene, write the run file, detect and measure events, write the catalogue.

    Parameters
    ----------
    out_dir : path
        Output folder (created): ``run.nc``, ``events.csv``, ``truth.csv``.
    threshold : float
        Detection threshold on slip rate [m/s].
    seed : int, optional
        Override the scene's seed.
    """
    from labquake.catalog import detect_events, synthetic
    from labquake.data_schema import open_run, write_catalog, write_run

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scene = dict(DEFAULT_SCENE)
    if seed is not None:
        scene["seed"] = int(seed)
    seconds = {}
    t0 = time.perf_counter()
    ds, truth = synthetic.gr_sequence(**scene, dtype=np.float32)
    ds.attrs["config"] = "\n".join(f"{k} = {v!r}" for k, v in scene.items())
    seconds["synthesize"] = time.perf_counter() - t0
    run_file = out / "run.nc"
    t0 = time.perf_counter()
    write_run(ds, run_file)
    seconds["write run file"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    events = detect_events(open_run(run_file), threshold)
    seconds["detect"] = time.perf_counter() - t0
    catalogue = write_catalog(events, out / "events.csv")
    write_catalog(truth.drop(columns=["role", "family"]), out / "truth.csv")
    dt = float(ds["time"][1] - ds["time"][0])
    dx = float(ds["x"][1] - ds["x"][0])
    _, recall, precision = synthetic.match_events(
        events, truth, time_tolerance=2 * dt, distance_tolerance=2 * dx
    )
    return RunSummary(run_file, catalogue, len(events), len(truth), recall, precision, seconds)


def format_summary(summary: RunSummary, events=None) -> str:
    """A plain-text summary table of a run."""
    from labquake.data_schema import read_catalog

    ev = read_catalog(summary.catalogue) if events is None else events
    lines = [
        f"run file   {summary.run_file}",
        f"catalogue  {summary.catalogue}",
        "",
        f"events detected      {summary.n_events:8d}   (true: {summary.n_true})",
        f"recall / precision   {summary.recall:8.3f} / {summary.precision:.3f}",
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
