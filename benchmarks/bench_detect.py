"""Detection benchmark: throughput against field size and block size, peak memory, and
accuracy against temporal decimation (speed against error).

Run:  python benchmarks/bench_detect.py [--quick]

Throughput is in samples (time x station) per second on one core, median of repeats;
peak memory is the tracemalloc peak of numpy/Python allocations during detection (HDF5's own
buffers are not counted).  The machine is shared: compare ratios within one run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
import tracemalloc
from pathlib import Path

import numpy as np

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

from labquake.catalog import detect_events, synthetic
from labquake.data_schema import open_run, write_run

THRESHOLD = 0.05


def _median_time(fn, repeats):
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _peak(fn):
    tracemalloc.start()
    try:
        out = fn()
        return tracemalloc.get_traced_memory()[1], out
    finally:
        tracemalloc.stop()


def throughput(sizes, blocks, compressions, repeats, workdir: Path):
    print("\n## Throughput (in memory, and chunked from a run file)")
    head = f"{'samples':>10} {'stations':>8} {'file':>6} {'mode':>13} {'Msamples/s':>11}"
    print(f"{head} {'peak MiB':>9} {'events':>7}")
    warm, _ = synthetic.crack(grid=synthetic.fault_grid(20, 1e-3, 200, 1e-7))
    detect_events(warm, THRESHOLD)  # compile / load the numba cache
    for n_main, nx in sizes:
        ds, _ = synthetic.gr_sequence(n_main, n_stations=nx, seed=1, dtype=np.float32)
        ds = ds.load()
        n = ds.slip_rate.size

        def run(ds=ds):
            return detect_events(ds, THRESHOLD)

        sec, ev = _median_time(run, repeats)
        mem, _ = _peak(run)
        rate, mib = n / sec / 1e6, mem / 2**20
        print(f"{n:10.3g} {nx:8d} {'-':>6} {'in memory':>13} {rate:11.1f} {mib:9.1f} {len(ev):7d}")
        for comp in compressions:
            path = workdir / f"run_{n}_{comp}.nc"
            write_run(ds, path, compression=comp)
            for block in blocks:

                def run_c(path=path, block=block):
                    return detect_events(open_run(path), THRESHOLD, block_rows=block)

                sec_c, ev_c = _median_time(run_c, repeats)
                mem_c, _ = _peak(run_c)
                same = len(ev_c) == len(ev) and np.array_equal(ev_c.moment, ev.moment)
                print(
                    f"{n:10.3g} {nx:8d} {comp or 'none':>6} {f'block {block}':>13} "
                    f"{n / sec_c / 1e6:11.1f} {mem_c / 2**20:9.1f} {len(ev_c):7d}"
                    f"{'' if same else '  DIFFERS'}"
                )
            path.unlink()


def decimation(factors, repeats):
    print("\n## Accuracy against temporal decimation (cell-averaged sampling of one sequence)")
    print(f"{'dt [ns]':>8} {'recall':>7} {'precision':>9} {'|dM0|/M0 med':>13} {'p90':>7} "
          f"{'|dt_hypo| med [ns]':>18} {'|dMw| max':>9} {'Msamples/s':>11}")  # fmt: skip
    base_dt = 2.5e-8
    for f in factors:
        dt = base_dt * f
        ds, truth = synthetic.gr_sequence(20, dt=dt, seed=5, n_stations=300, dtype=np.float32)
        ds = ds.load()
        sec, ev = _median_time(lambda ds=ds: detect_events(ds, THRESHOLD), repeats)
        dx = float(ds.x[1] - ds.x[0])
        pairs, recall, precision = synthetic.match_events(
            ev, truth, time_tolerance=2 * dt, distance_tolerance=2 * dx
        )
        tr, d = truth.iloc[pairs[:, 0]], ev.iloc[pairs[:, 1]]
        err = np.abs(d.moment.to_numpy() / tr.moment.to_numpy() - 1)
        th = np.abs(d.t_hypo.to_numpy() - tr.t_hypo.to_numpy())
        dmw = np.abs(d.magnitude.to_numpy() - tr.magnitude.to_numpy())
        print(
            f"{dt * 1e9:8.1f} {recall:7.3f} {precision:9.3f} {np.median(err):13.4f} "
            f"{np.quantile(err, 0.9):7.4f} {np.median(th) * 1e9:18.2f} {dmw.max():9.3f} "
            f"{ds.slip_rate.size / sec / 1e6:11.1f}"
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, one repeat")
    args = parser.parse_args()
    repeats = 1 if args.quick else 3
    sizes = [(10, 200), (40, 500)] if args.quick else [(20, 500), (80, 500), (80, 2000)]
    blocks = [4096, 65536] if args.quick else [1024, 16384, 131072]
    with tempfile.TemporaryDirectory() as tmp:
        throughput(sizes, blocks, ["gzip", "lzf", None], repeats, Path(tmp))
    decimation([1, 2, 4, 8, 16] if not args.quick else [1, 4, 16], repeats)


if __name__ == "__main__":
    main()
