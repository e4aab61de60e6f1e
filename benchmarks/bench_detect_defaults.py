"""Choose the detection defaults on synthetic ruptures in a simulated fault's own noise.

    python benchmarks/bench_detect_defaults.py labquake-run/run.nc [--json out.json]

The noise is the run's own record: its loading stage, without the windows of its
fault-wide slip episodes (events at 5 × the loading velocity over >= 30 % of the stations
and >= 3 samples, each widened by 1 µs before and 3 µs after), cut into pieces of
``PIECE`` rows that are drawn at random, flipped along the fault at random, and laid end
to end.  So the noise has the record's own spectrum, tails, creep and bursts.

On it, ruptures are rendered (:func:`labquake.catalog.synthetic.render`): Poisson times;
extents log-uniform from one station to the whole fault (every size class populated, so
that the choice does not hang on a b-value);
crack fronts at 0.5–0.9 of the S-wave speed; slip rates log-uniform between 1 and 4 times
the run's own 5 × V_load threshold (the run's fault-wide episodes reach 1.6–4 ×); rise
times from crack scaling (extent / rupture speed): a rupture over one station lasts a few
ns, far below a sample.

Every combination of the grid below is scored by F1 (harmonic mean of recall and
precision; a detected event matches a true one within 1 µs and 3 stations of its
hypocentre) over ``TRAIN`` seeds; the best is then scored on ``TEST`` seeds that played no
part in the choice.  Recall counts the *resolved* true ruptures, those that last at least
3 samples (shorter ones cannot be told from a noise burst of the same record by anything
in it); precision counts a detection as right when it matches any true rupture.  The
defaults of ``labquake.catalog.catalogue`` are the best here (among equal scores, the one
they name); docs/detection.md has the table.
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import time

import numpy as np

from labquake.catalog import detect_events
from labquake.catalog.catalogue import DETECTION_DEFAULTS, loading_start
from labquake.catalog.noise import noise_floor
from labquake.catalog.synthetic import Rupture, match_events, render
from labquake.data_schema import open_run

PIECE = 64  # rows of noise drawn at a time
TRAIN = range(0, 8)
TEST = range(100, 108)
GRID = {
    "noise_sigmas": [0.0, 3.0, 4.0, 6.0, 8.0],
    "min_duration_samples": [1, 2, 3, 4],
    "min_stations": [1, 2, 3, 4, 6],
    "off_fraction": [1.0, 0.5],
}


def quiet_record(path):
    run = open_run(path)
    history = open_run(path, group="history")
    t = run["time"].values
    t0 = loading_start(history)
    i0 = int(np.searchsorted(t, t0)) if t0 is not None else 0
    v = np.asarray(run["slip_rate"].values[i0:], float)
    tt = t[i0:]
    v_load = float(run.attrs["loading_velocity"])
    ev = detect_events(run.isel(time=slice(i0, None)), 5 * v_load)
    dt = float(np.median(np.diff(t)))
    big = ev[(ev.n_stations >= 0.3 * v.shape[1]) & (ev.duration >= 2 * dt * 0.999)]
    keep = np.ones(tt.size, bool)
    for r in big.itertuples():
        keep &= ~((tt >= r.t_start - 1e-6) & (tt <= r.t_end + 3e-6))
    return {
        "v": v, "keep": keep, "x": run["x"].values, "dt": dt, "v_load": v_load,
        "c_s": float(run.attrs.get("s_wave_speed", math.sqrt(27.1e9 / 2700.0))),
        "episodes": big, "noise": noise_floor(run, t_start=t0),
        "peak_ratio": (big.peak_slip_rate / (5 * v_load)).to_numpy(),
    }  # fmt: skip


def noise_field(rec, n_t, rng):
    """Pieces of the quiet record, drawn at random, flipped at random, end to end."""
    starts = [s for s in range(0, rec["v"].shape[0] - PIECE)
              if rec["keep"][s : s + PIECE].all()]  # fmt: skip
    if not starts:
        raise ValueError("the record has no quiet stretch of PIECE rows")
    out = []
    while sum(p.shape[0] for p in out) < n_t:
        s = starts[rng.integers(len(starts))]
        piece = rec["v"][s : s + PIECE]
        out.append(piece[:, ::-1] if rng.random() < 0.5 else piece)
    return np.concatenate(out)[:n_t]


def synthetic(rec, seed, n_events=60):
    rng = np.random.default_rng(seed)
    x, dt = rec["x"], rec["dt"]
    length = x[-1] - x[0]
    dx = length / (x.size - 1)
    t_now, ruptures = 5e-6, []
    for _ in range(n_events):
        t_now += rng.exponential(8e-6)
        L = dx * (length / dx) ** rng.random()
        left = x[0] + rng.random() * (length - L)
        x0 = left + rng.random() * L
        v_r = rng.uniform(0.5, 0.9) * rec["c_s"]
        rate = 5 * rec["v_load"] * math.exp(rng.uniform(0.0, math.log(4.0)))
        rise = L / v_r
        ruptures.append(Rupture(t0=t_now, x0=x0, x_left=left, x_right=left + L, v_r=v_r,
                                slip_rate=rate, rise_time=rise, stress_drop=3e6))  # fmt: skip
        t_now += L / v_r + rise + 2e-6
    t = np.arange(int((t_now + 10e-6) / dt)) * dt
    ds, truth = render(ruptures, x, t, noise=noise_field(rec, t.size, rng), seed=rng)
    ds.attrs["loading_velocity"] = rec["v_load"]
    return ds, truth


def detect(ds, params, rec, noise):
    v_load = rec["v_load"]
    thr = max(5 * v_load, noise.level(params["noise_sigmas"]) if params["noise_sigmas"] else 0)
    off = min(thr, max(params["off_fraction"] * thr, noise.level(2.0)))
    return detect_events(ds, thr, off, min_duration=(params["min_duration_samples"] - 1)
                         * rec["dt"] * (1 - 1e-9), min_stations=params["min_stations"])  # fmt: skip


def score(found, truth, rec):
    tol = {"time_tolerance": 1e-6, "distance_tolerance": 3 * (rec["x"][1] - rec["x"][0])}
    resolved = truth[truth["duration"] >= 2 * rec["dt"] * (1 - 1e-9)]
    _, recall, _ = match_events(found, resolved, **tol)
    _, _, precision = match_events(found, truth, **tol)
    f1 = 0.0 if recall + precision == 0 else 2 * recall * precision / (recall + precision)
    return f1, recall, precision


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run", help="a solver run file (the demo's)")
    ap.add_argument("--json", default=None)
    args = ap.parse_args(argv)
    t0 = time.perf_counter()
    rec = quiet_record(args.run)
    nf = rec["noise"]
    print(f"noise floor: median {nf.median:.3f} m/s, sigma {nf.sigma:.3f} m/s "
          f"({100 * nf.quiet_fraction:.1f} % quiet); 5 V_load = {5 * rec['v_load']:.3f} m/s; "
          f"{len(rec['episodes'])} fault-wide episodes left out, peak rates "
          f"{np.round(rec['peak_ratio'], 2).tolist()} x 5 V_load")  # fmt: skip
    sets = {s: synthetic(rec, s) for s in (*TRAIN, *TEST)}
    rows = []
    keys = list(GRID)
    for combo in itertools.product(*GRID.values()):
        params = dict(zip(keys, combo, strict=True))
        f = [score(detect(sets[s][0], params, rec, nf), sets[s][1], rec) for s in TRAIN]
        mean = np.mean(np.array(f), axis=0)
        rows.append((float(mean[0]), params, float(mean[1]), float(mean[2])))
    rows.sort(key=lambda r: -r[0])
    print(f"{'F1 train':>8} {'recall':>6} {'prec':>6}  " + "  ".join(f"{k:>20}" for k in keys))
    for f1, params, rc, pr in rows[:10]:
        print(f"{f1:8.3f} {rc:6.3f} {pr:6.3f}  " + "  ".join(f"{params[k]:>20g}" for k in keys))
    print("best train F1 with each value of each parameter (the others free):")
    for k in keys:
        cells = []
        for value in GRID[k]:
            f = max(r[0] for r in rows if r[1][k] == value)
            cells.append(f"{value:g}: {f:.3f}")
        print(f"  {k:>20}  " + "   ".join(cells))
    # among the ties (equal train F1), the one the module's defaults name
    chosen = {k: float(getattr(DETECTION_DEFAULTS, k)) for k in keys}
    best = next((r[1] for r in rows if r[1] == chosen and r[0] >= rows[0][0] - 1e-12),
                rows[0][1])
    train = next((r[0] for r in rows if r[1] == chosen), math.nan)
    print(f"the defaults {chosen}: train F1 {train:.3f}"
          + (" (the best)" if best == chosen else f"; the best: {best}"))  # fmt: skip
    today = {"noise_sigmas": 0.0, "min_duration_samples": 1, "min_stations": 1,
             "off_fraction": 1.0}  # fmt: skip
    out = {"noise": {"median": nf.median, "sigma": nf.sigma}, "best": best,
           "defaults": chosen, "test": {}}  # fmt: skip
    scored = [("best", best), ("5 V_load alone (before)", today)]
    if best != chosen:
        scored.insert(1, ("defaults", chosen))
    for name, params in scored:
        f = [score(detect(sets[s][0], params, rec, nf), sets[s][1], rec) for s in TEST]
        med = np.median(np.array(f), axis=0)
        lo, hi = np.min([r[0] for r in f]), np.max([r[0] for r in f])
        out["test"][name] = {"f1": float(med[0]), "recall": float(med[1]),
                             "precision": float(med[2]),
                             "f1_range": [float(lo), float(hi)]}  # fmt: skip
        print(f"held-out seeds, {name}: F1 {med[0]:.3f} ({lo:.3f}-{hi:.3f}), recall "
              f"{med[1]:.3f}, precision {med[2]:.3f}")  # fmt: skip
    print(f"{time.perf_counter() - t0:.1f} s")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
