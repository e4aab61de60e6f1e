"""Families on the map: the default threshold on ETAS catalogues in the Swiss rectangle,
beside bruces, and the speed of the map search.

    python benchmarks/bench_families_map.py [--seeds 0:5] [--sets M1,M2,M3] [--variants]
        [--speed]

ETAS table: for every parameter set of ``ETAS_MAP_SETS`` and seed of
``etas_sequence_map``, the F1 of "triggered" (an event is linked to a parent) with the
default threshold of ``cluster_events`` (epicentral distance chosen automatically), the
best threshold in hindsight on the same η values (``best_triggered_f1``), their ratio,
and bruces' ``Catalog.fit_cutoff_threshold(d=1.6, w=1)`` on its own η (epicentres in UTM,
km, years; "none" when it finds no bimodal distribution and so links nothing).
``--variants`` adds, per set, the mean F1 of the along-fault rules applied on the map
(median distance floor, count rule / 1-D antimode), of the hypocentral distance, and of
coordinates rounded to 0.01°.  ``--speed`` times the k-d tree search against the O(N²)
one.
"""

from __future__ import annotations

import argparse
import logging
import time
import warnings

import numpy as np
import pandas as pd

from labquake.catalog.cluster import cluster_events, nearest_neighbours_map
from labquake.catalog.sequences import (
    ETAS_MAP_SETS,
    YEAR,
    best_triggered_f1,
    etas_sequence_map,
    triggered_f1,
)

TRUTH = ["family_id", "role", "parent_id", "generation"]


def bruces_f1(truth):
    """bruces' cutoff threshold on its own η: F1 of "triggered", or None without one."""
    try:
        import bruces
    except ImportError:
        return float("nan")
    origin = pd.Timestamp("2000-01-01") + pd.to_timedelta(truth["t_hypo"].to_numpy(), unit="s")
    cat = bruces.Catalog(
        origin_times=origin.to_numpy(),
        latitudes=truth["latitude"].to_numpy(),
        longitudes=truth["longitude"].to_numpy(),
        magnitudes=truth["magnitude"].to_numpy(),
    )
    logging.disable(logging.WARNING)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            e0 = cat.fit_cutoff_threshold(d=1.6, w=1.0)
    except (RuntimeError, TypeError):  # its least-squares fit can fail outright
        e0 = None
    finally:
        logging.disable(logging.NOTSET)
    if e0 is None:
        return None
    T, R = cat.time_space_distances(1.6, 1.0, False, return_logs=True, prune_nans=False)
    linked = np.isfinite(T + R) & (T + R < e0)
    true = truth["parent_id"].to_numpy() >= 0
    return 2.0 * np.sum(linked & true) / (linked.sum() + true.sum())


def _median_floor(ev):
    """The along-fault floor rule on the map: the median nearest-distinct-neighbour
    distance."""
    from scipy.spatial import cKDTree

    from labquake.catalog import _cluster_map_kernels as mk
    from labquake.catalog.cluster import _map_arrays, epicentral_distance

    u = np.unique(np.c_[ev["latitude"], ev["longitude"]], axis=0)
    xyz = mk.cartesian(*_map_arrays(u[:, 0], u[:, 1], None), False)
    j = cKDTree(xyz).query(xyz, k=2)[1][:, 1]
    return float(np.median(epicentral_distance(u[:, 0], u[:, 1], u[j, 0], u[j, 1])))


def etas_row(name, seed, variants=False):
    truth = etas_sequence_map(seed=seed, **ETAS_MAP_SETS[name])
    ev = truth.drop(columns=TRUTH)
    t0 = time.perf_counter()
    out = cluster_events(ev)
    wall = time.perf_counter() - t0
    f, best = triggered_f1(out, truth), best_triggered_f1(out, truth)
    th = out.attrs["clustering"]["threshold"]
    row = {
        "set": name,
        "seed": seed,
        "events": len(ev),
        "triggered": f["true"],
        "f1": f["f1"],
        "best": best["f1"],
        "ratio": f["f1"] / best["f1"],
        "bruces": bruces_f1(truth),
        "linked": f["found"],
        "linked_best": best["found"],
        "dip": th.get("dip_ratio", np.nan),
        "r_min": out.attrs["clustering"]["r_min"],
        "wall_s": wall,
    }
    if variants:
        old = cluster_events(ev, r_min=_median_floor(ev), threshold_rule_2d="count")
        row["f1_fault_rules"] = triggered_f1(old, truth)["f1"]
        row["ratio_fault_rules"] = row["f1_fault_rules"] / best_triggered_f1(old, truth)["f1"]
        hyp = cluster_events(ev, distance="hypocentral")
        row["f1_hypocentral"] = triggered_f1(hyp, truth)["f1"]
        row["ratio_hypocentral"] = row["f1_hypocentral"] / best_triggered_f1(hyp, truth)["f1"]
        rounded = ev.assign(latitude=ev["latitude"].round(2), longitude=ev["longitude"].round(2))
        rnd = cluster_events(rounded)
        row["f1_rounded"] = triggered_f1(rnd, truth)["f1"]
        row["ratio_rounded"] = row["f1_rounded"] / best_triggered_f1(rnd, truth)["f1"]
    return row


def speed(sizes=(1_000, 10_000, 100_000)):
    rows = []
    for n in sizes:
        truth = etas_sequence_map(n / 2.5 / (10 * YEAR), branching_ratio=0.6, seed=0)
        ev = truth.drop(columns=TRUTH)
        args = tuple(ev[c].to_numpy() for c in ("t_hypo", "latitude", "longitude", "magnitude"))
        nearest_neighbours_map(*(a[:50] for a in args), brute_force=True)  # compile
        t0 = time.perf_counter()
        par, _, _, _ = nearest_neighbours_map(*args)
        tree = time.perf_counter() - t0
        brute = differ = None
        if len(ev) <= 20_000:
            t0 = time.perf_counter()
            par_b, _, _, _ = nearest_neighbours_map(*args, brute_force=True)
            brute = time.perf_counter() - t0
            differ = int(np.sum(par != par_b))
        t0 = time.perf_counter()
        cluster_events(ev)
        rows.append(
            {
                "events": len(ev),
                "tree_s": tree,
                "brute_s": brute,
                "parents_differ": differ,
                "cluster_events_s": time.perf_counter() - t0,
            }
        )
    return pd.DataFrame(rows)


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", default="0:5", help="a:b, the seeds a..b-1")
    parser.add_argument("--sets", default=",".join(ETAS_MAP_SETS))
    parser.add_argument("--variants", action="store_true")
    parser.add_argument("--speed", action="store_true")
    args = parser.parse_args(argv)
    a, b = (int(v) for v in args.seeds.split(":"))
    rows = [
        etas_row(name, seed, args.variants) for name in args.sets.split(",") for seed in range(a, b)
    ]
    df = pd.DataFrame(rows)
    pd.set_option("display.width", 250)
    print(df.round(3).to_string(index=False))
    print("\n| set | seed | events | triggered | F1 default | F1 hindsight | ratio | F1 bruces |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        br = "none" if r["bruces"] is None else f"{r['bruces']:.3f}"
        print(
            f"| {r['set']} | {r['seed']} | {r['events']} | {r['triggered']} | {r['f1']:.3f} | "
            f"{r['best']:.3f} | {r['ratio']:.3f} | {br} |"
        )
    print("\nsummary per set: mean (worst)")
    for name, g in df.groupby("set"):
        has = g[g["bruces"].notna()]
        has = has[has["bruces"].map(lambda v: v is not None)]
        line = (
            f"{name}: {len(g)} catalogues, F1 {g.f1.mean():.3f} ({g.f1.min():.3f}), hindsight "
            f"{g.best.mean():.3f}, ratio {g.ratio.mean():.3f} ({g.ratio.min():.3f}), within "
            f"10 %: {(g.ratio >= 0.9).sum()}/{len(g)}; bruces finds a threshold on "
            f"{len(has)}: F1 {has.bruces.astype(float).mean():.3f} against "
            f"{has.f1.mean():.3f}, ours >= bruces on {(has.f1 >= has.bruces).sum()}, "
            f"largest deficit {(has.bruces - has.f1).max():.3f}"
        )
        if args.variants:
            line += (
                f"; fault rules F1 {g.f1_fault_rules.mean():.3f} (ratio "
                f"{g.ratio_fault_rules.mean():.3f}, worst {g.ratio_fault_rules.min():.3f}); "
                f"hypocentral {g.f1_hypocentral.mean():.3f} ({g.ratio_hypocentral.min():.3f}); "
                f"rounded 0.01° {g.f1_rounded.mean():.3f} ({g.ratio_rounded.min():.3f})"
            )
        print(line)
    if args.speed:
        print()
        print(speed().round(4).to_string(index=False))


if __name__ == "__main__":
    main()
