"""Streaming run-file writer: throughput, bytes per row and per simulated ms, flat memory.

    python benchmarks/bench_output.py [--quick] [--stations 1000] [--rows 20000]

The full-scale S45 samples ~1000 stations every 100 steps of 0.2 ns: 5e4 rows per simulated
ms, 2.5e5 rows over its 5 ms.  Rows here are a smooth, noisy field (a slip-rate pulse
travelling along the fault over a creeping background, stresses around 45 MPa) written in
blocks of 256 rows as the solver does, for each compression.  Prints a table; speed is
measured here, never asserted in tests.
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

import numpy as np

from labquake.solver.drivers.fault import FAULT_HISTORY
from labquake.solver.output.writer import RunWriter

ROWS_PER_MS = 1e-3 / (100 * 0.2e-9)  # S45: a row every 100 steps of 0.2 ns


def _block(k, rows, x, rng):
    t = (k * rows + np.arange(rows))[:, None] * 20e-9
    front = (t * 3000.0) % x[-1]
    pulse = 2.0 * np.exp(-(((x[None] - front) / 2e-4) ** 2))
    rate = 0.02 + pulse + 1e-3 * rng.standard_normal((rows, x.size))
    return {
        "slip_rate": rate,
        "slip": 1e-6 * k + 1e-8 * np.cumsum(rate, axis=0),
        "shear_stress": 12e6 + 1e5 * rng.standard_normal((rows, x.size)),
        "normal_stress": 45e6 + 1e5 * rng.standard_normal((rows, x.size)),
    }


def bench(stations, rows, compression):
    x = np.linspace(0, 6e-3, stations)
    rng = np.random.default_rng(0)
    block = 256
    blocks = [_block(k, block, x, rng) for k in range(4)]  # generated once: time the writer
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "run.nc"
        attrs = {"schema_version": "1", "source": "bench", "shear_modulus": 2.71e10,
                 "out_of_plane_width": 1.0}  # fmt: skip
        # (compressed rows are not kill-safe, RunWriter: measured here for what they save)
        w = RunWriter(path, x, attrs, FAULT_HISTORY, compression=compression,
                      compress_rows=compression is not None)  # fmt: skip
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t0 = time.perf_counter()
        written = 0
        k = 0
        while written < rows:
            times = (written + np.arange(block)) * 20e-9
            w.append_fault(times, blocks[k % 4])
            w.flush("running")
            written += block
            k += 1
        w.close("complete")
        wall = time.perf_counter() - t0
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        size = path.stat().st_size
    raw = written * stations * 4 * 8
    return {
        "rows_per_s": written / wall,
        "mb_per_s": raw / wall / 1e6,
        "bytes_per_row": size / written,
        "mb_per_simulated_ms": size / written * ROWS_PER_MS / 1e6,
        "ratio": raw / size,
        "rss_growth_mb": (rss1 - rss0) / 1024,
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--stations", type=int, default=1000)
    parser.add_argument("--rows", type=int, default=20000)
    args = parser.parse_args(argv)
    rows = 2560 if args.quick else args.rows
    print(f"\n## Streaming writer: {args.stations} stations, {rows} rows in blocks of 256, "
          "flushed after each block\n")  # fmt: skip
    print("| compression | rows/s | raw MB/s | bytes/row | MB per simulated ms (S45) | "
          "compression ratio | peak RSS growth [MB] |")  # fmt: skip
    print("|---|---:|---:|---:|---:|---:|---:|")
    for comp in ("gzip", "lzf", None):
        r = bench(args.stations, rows, comp)
        print(
            f"| {comp} | {r['rows_per_s']:.0f} | {r['mb_per_s']:.0f} | "
            f"{r['bytes_per_row']:.0f} | {r['mb_per_simulated_ms']:.0f} | "
            f"{r['ratio']:.2f} | {r['rss_growth_mb']:.1f} |"
        )
    print(
        f"\nS45 writes {ROWS_PER_MS:.0f} rows per simulated ms, {5 * ROWS_PER_MS:.0f} over "
        "its 5 ms."
    )


if __name__ == "__main__":
    main()
