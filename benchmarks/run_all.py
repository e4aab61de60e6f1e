"""Run every labquake benchmark and print their tables: ``python benchmarks/run_all.py``.

Each benchmark runs in its own process (one numba thread), one after the other, so their
timings do not disturb each other.  ``--quick`` gives a short smoke run of each.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent

# benchmark -> (arguments of a full run, arguments of a quick run)
BENCHMARKS = {
    "bench_detect.py": ([], ["--quick"]),
    "bench_cluster.py": ([], ["--repeats", "1"]),
    "bench_stats.py": ([], ["--quick"]),
    "bench_solver.py": ([], ["--max-grains", "10000", "--repeats", "1"]),
    "bench_contact_floor.py": ([], ["--rounds", "2"]),
    "bench_continuum.py": ([], ["--quick"]),
    "bench_output.py": ([], ["--quick"]),
    "bench_fault.py": ([], ["--quick"]),
    "bench_labquake.py": ([], ["--quick"]),
}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a short run of each benchmark")
    parser.add_argument("only", nargs="*", help="run only these (e.g. detect cluster)")
    args = parser.parse_args()
    env = {**os.environ, "NUMBA_NUM_THREADS": "1"}
    failed = []
    for script, (full, quick) in BENCHMARKS.items():
        name = script.removeprefix("bench_").removesuffix(".py")
        if args.only and name not in args.only:
            continue
        print(f"\n# {name}  ({script} {' '.join(quick if args.quick else full)})", flush=True)
        t0 = time.perf_counter()
        cmd = [sys.executable, str(HERE / script), *(quick if args.quick else full)]
        rc = subprocess.call(cmd, env=env)
        print(f"# {name}: {time.perf_counter() - t0:.0f} s, exit {rc}", flush=True)
        if rc:
            failed.append(name)
    if failed:
        print(f"failed: {', '.join(failed)}", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
