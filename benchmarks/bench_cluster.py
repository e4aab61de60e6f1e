"""Benchmark: nearest-neighbour clustering against N, beside bruces, and catalogue export.

Run ``python benchmarks/bench_cluster.py`` (add ``--full`` for 1e6 events, bruces at
1e5, the exact threshold fit at 1e6 and QuakeML export at 1e5; ``--only export`` etc.
for one table).  Prints Markdown tables of median wall times over repeats; the "error"
columns compare the parents and log10 η with the O(N²) reference (N ≤ 1e4) and with
bruces' nearest-neighbour distances on the same input, the binned threshold fit with the
exact one (and with the threshold's bootstrap sampling error), and the direct QuakeML
writer's bytes with ObsPy's serializer of the same catalogue (the path used before).

Input: :func:`labquake.catalog.sequences.family_sequence` with ``N/5`` background events
(about five events per family), so times, positions and magnitudes are those of a
clustered catalogue.  bruces (Zaliapin–Ben-Zion implementation of ``bruces.decluster``,
https://github.com/keurfonluu/bruces) is called at its numba kernel
``bruces._common.time_space_distances_catalog`` on the same float arrays (its
``Catalog`` class would convert times to decimal years), with ``d = d_f = 1``,
``w = b = 1``, y = z = 0, so its T + R is log10 η of labquake with ``q = 0.5`` and no
distance floor (``r_min = 0``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import numba
import numpy as np


def timed(fn, repeats, *args, **kwargs):
    times = []
    out = None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*args, **kwargs)
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def catalogue(n, seed=0):
    from labquake.catalog.sequences import family_sequence

    ev = family_sequence(max(n // 5, 1), duration=max(n // 5, 1) / 150.0, seed=seed)
    ev = ev.iloc[:n].copy() if len(ev) > n else ev
    return ev.drop(columns=["family_id", "role", "parent_id"])


def bench_clustering(sizes, bruces_max, repeats):
    from labquake.catalog import _cluster_kernels as K
    from labquake.catalog.cluster import cluster_events, nearest_neighbours

    try:
        from bruces._common import time_space_distances_catalog
    except ImportError:  # pragma: no cover - optional comparison
        time_space_distances_catalog = None
    threads = numba.config.NUMBA_NUM_THREADS
    # compile everything once
    small = catalogue(200)
    t, x, m = (small[c].to_numpy() for c in ("t_hypo", "x_hypo", "magnitude"))
    nearest_neighbours(t, x, m, r_min=0.0)
    K.nearest_neighbour_brute(t, x, x, x, m, 1.0, 1.0, 0.0)
    cluster_events(small)
    if time_space_distances_catalog is not None:
        z = np.zeros_like(t)
        time_space_distances_catalog(t, x, z, z, m, 1.0, 1.0, False)

    rows = []
    for n in sizes:
        ev = catalogue(n)
        t, x, m = (ev[c].to_numpy() for c in ("t_hypo", "x_hypo", "magnitude"))
        z = np.zeros_like(t)
        reps = repeats if n <= 100_000 else 1
        numba.set_num_threads(1)
        t_tree, (par, eta, _, _) = timed(nearest_neighbours, reps, t, x, m, r_min=0.0)
        t_full, _ = timed(cluster_events, reps, ev)
        row = {"n": len(ev), "tree": t_tree, "cluster_events": t_full}
        if n <= 10_000:
            order = np.argsort(t, kind="stable")
            ts, xs, ms = t[order], x[order], m[order]
            t_brute, (pb, _) = timed(
                K.nearest_neighbour_brute, 1, ts, xs, xs, xs, ms, 1.0, 1.0, 0.0
            )
            ref = np.full(t.size, -1)
            ref[order[pb >= 0]] = order[pb[pb >= 0]]
            row["brute"] = t_brute
            row["parents_differ"] = int(np.sum(ref != par))
        if time_space_distances_catalog is not None and n <= bruces_max:
            reps_b = 1 if n > 10_000 else repeats
            t_b1, (T, R) = timed(
                time_space_distances_catalog, reps_b, t, x, z, z, m, 1.0, 1.0, False
            )
            numba.set_num_threads(threads)
            t_bn, _ = timed(time_space_distances_catalog, reps_b, t, x, z, z, m, 1.0, 1.0, False)
            ok = par >= 0
            row["bruces_1"] = t_b1
            row["bruces_n"] = t_bn
            row["max_dlog_eta"] = float(np.max(np.abs(np.log10(eta[ok]) - (T + R)[ok])))
        numba.set_num_threads(threads)
        rows.append(row)
        print(f"  done N={len(ev)}", flush=True)

    def cell(row, key, fmt="{:.3g}"):
        return fmt.format(row[key]) if key in row else "–"

    print(f"\n### Nearest-neighbour parents against N (median of {repeats}; seconds)\n")
    print(
        "| N | labquake tree, 1 thread | cluster_events (all), 1 thread | O(N²) reference, "
        f"1 thread | bruces, 1 thread | bruces, {threads} threads | parents ≠ reference | "
        "max abs Δlog10 η vs bruces |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(
            f"| {r['n']} | {cell(r, 'tree')} | {cell(r, 'cluster_events')} | {cell(r, 'brute')}"
            f" | {cell(r, 'bruces_1')} | {cell(r, 'bruces_n')} | {cell(r, 'parents_differ', '{}')}"
            f" | {cell(r, 'max_dlog_eta', '{:.1e}')} |"
        )
    return rows


def bench_threshold(sizes, repeats, exact_max):
    """Binned against exact mixture fit of log10 η: time, threshold difference, and the
    sampling error of the threshold (bootstrap standard deviation, 20 resamples)."""
    from labquake.catalog._eta_threshold import estimate_eta0
    from labquake.catalog.cluster import nearest_neighbours

    rng = np.random.default_rng(0)
    rows = []
    for n in sizes:
        ev = catalogue(n)
        par, eta, _, _ = nearest_neighbours(
            *(ev[c].to_numpy() for c in ("t_hypo", "x_hypo", "magnitude"))
        )
        y = np.log10(eta[par >= 0])
        t_bin, fast = timed(estimate_eta0, repeats, y, binned=True)
        row = {"n": y.size, "binned": t_bin, "eta0": fast["log10_eta0"]}
        if y.size <= exact_max:
            t_ex, exact = timed(estimate_eta0, 1 if y.size > 100_000 else repeats, y, binned=False)
            row["exact"] = t_ex
            row["diff"] = abs(fast["log10_eta0"] - exact["log10_eta0"])
        boot = [estimate_eta0(rng.choice(y, y.size), binned=True)["log10_eta0"] for _ in range(20)]
        row["boot_sd"] = float(np.std(boot))
        rows.append(row)
    print(f"\n### Threshold fit of log10 η (median of {repeats}; seconds)\n")
    print(
        "| links | exact EM | binned EM | log10 η0 | abs Δlog10 η0 binned − exact "
        "| bootstrap sd of log10 η0 |"
    )
    print("|---|---|---|---|---|---|")
    for r in rows:
        ex = f"{r['exact']:.3g}" if "exact" in r else "–"
        df = f"{r['diff']:.1e}" if "diff" in r else "–"
        print(
            f"| {r['n']} | {ex} | {r['binned']:.3g} | {r['eta0']:.4f} | {df} | {r['boot_sd']:.2g} |"
        )


def export_cases(ev, tmp, obspy):
    """(name, callable) of the export steps timed, on files in ``tmp``."""
    from obspy import read_events

    from labquake.catalog.quakeml import (
        NAMESPACE,
        from_obspy,
        read_quakeml,
        read_quakeml_catalog,
        to_obspy,
        write_quakeml,
    )
    from labquake.data_schema import read_catalog, write_catalog

    xml, ref, csv, pq = (tmp / f for f in ("events.xml", "obspy.xml", "ev.csv", "ev.parquet"))

    def obspy_write():  # write_quakeml before the direct writer
        to_obspy(ev).write(str(ref), format="QUAKEML", validate=True, nsmap={"lq": NAMESPACE})

    cases = [
        ("direct write_quakeml (validate=True)", lambda: write_quakeml(ev, xml)),
        (
            "direct write_quakeml (validate='relaxng')",
            lambda: write_quakeml(ev, xml, validate="relaxng"),
        ),
        ("direct write_quakeml (validate=False)", lambda: write_quakeml(ev, xml, validate=False)),
        ("direct read_quakeml", lambda: read_quakeml(xml)),
    ]
    if obspy:
        cases += [
            ("ObsPy: to_obspy", lambda: to_obspy(ev)),
            ("ObsPy: to_obspy + Catalog.write (validate=True)", obspy_write),
            (
                "ObsPy: from_obspy(read_quakeml_catalog)",
                lambda: from_obspy(read_quakeml_catalog(ref)),
            ),
            ("ObsPy: from_obspy(obspy.read_events)", lambda: from_obspy(read_events(str(ref)))),
        ]
    cases += [
        ("write_catalog CSV", lambda: write_catalog(ev, csv)),
        ("read_catalog CSV", lambda: read_catalog(csv)),
        ("write_catalog Parquet", lambda: write_catalog(ev, pq)),
        ("read_catalog Parquet", lambda: read_catalog(pq)),
    ]
    return cases, (xml, ref, csv, pq)


def bench_export(sizes, repeats, obspy_max):
    """QuakeML through ObsPy's object model (the writer and reader before) against the
    direct writer and reader; CSV and Parquet for scale."""
    from labquake.catalog.cluster import cluster_events
    from labquake.catalog.quakeml import read_quakeml

    for n in sizes:
        ev = cluster_events(catalogue(n))
        rows = []
        with tempfile.TemporaryDirectory() as tmp:
            cases, (xml, ref, csv, pq) = export_cases(ev, Path(tmp), n <= obspy_max)
            for name, fn in cases:
                seconds, _ = timed(fn, repeats)
                rows.append((name, seconds))
                print(f"  N={len(ev)} {name}: {seconds:.3g} s", flush=True)
            back = read_quakeml(xml)  # written last by validate=False: same bytes
            exact = back.equals(ev) and back.attrs == ev.attrs
            same = xml.read_bytes() == ref.read_bytes() if n <= obspy_max else None
            size = {p.suffix: os.path.getsize(p) for p in (xml, csv, pq)}
        print(f"\n### Export of {len(ev)} events, {ev.shape[1]} columns (median of {repeats})\n")
        print("| step | seconds | µs per event |")
        print("|---|---|---|")
        for name, s in rows:
            print(f"| {name} | {s:.3g} | {1e6 * s / len(ev):.0f} |")
        print(
            f"\nDirect file byte-identical to ObsPy's: {same}; read_quakeml equals the table "
            f"exactly: {exact}.  File sizes: QuakeML {size['.xml'] / 1e6:.1f} MB, "
            f"CSV {size['.csv'] / 1e6:.1f} MB, Parquet {size['.parquet'] / 1e6:.1f} MB"
        )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--full", action="store_true", help="1e6 events; bruces up to 1e5")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--only",
        nargs="+",
        default=["cluster", "threshold", "export"],
        choices=["cluster", "threshold", "export"],
        help="which tables to print",
    )
    parser.add_argument(
        "--export-sizes", type=int, nargs="+", help="catalogue sizes of the export table"
    )
    args = parser.parse_args(argv)
    sizes = [1_000, 3_000, 10_000, 30_000, 100_000]
    if args.full:
        sizes.append(1_000_000)
    print(f"numba {numba.__version__}, {numba.config.NUMBA_NUM_THREADS} threads available")
    if "cluster" in args.only:
        bench_clustering(sizes, 100_000 if args.full else 30_000, args.repeats)
    if "threshold" in args.only:
        bench_threshold(sizes, args.repeats, 1_000_000 if args.full else 100_000)
    if "export" in args.only:
        exports = args.export_sizes or ([1_000, 10_000, 100_000] if args.full else [1_000, 10_000])
        bench_export(exports, args.repeats, obspy_max=10_000)


if __name__ == "__main__":
    main()
