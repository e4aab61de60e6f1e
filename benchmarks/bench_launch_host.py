"""The host's share of a device step, measured on the CPU without a device: the kernels
one step of the device time loop launches and their arguments (counted under numba's CUDA
simulator on the small periodic shear assembly), then numba-cuda's own preparation of those
arguments (``_Kernel._prepare_args``, which turns each argument of each launch into the C
values the driver is given) timed on this machine, and the floor it puts under the
``sawcut-S45``'s wall time however fast the device is.

    python benchmarks/bench_launch_host.py [--repeats 5]

A device array argument becomes 5 + 2 ndim C values, prepared again at every launch. The
driver's launch call and numba's choice of the compiled kernel are not timed here, so the
figures are a lower bound on the host's seconds per step; ``labquake bench --device cuda``
measures the whole (its ``launch_probe``) where a device is at hand.  Medians of repeats.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

# the station launches, made once per sample (every 100 steps by default), not every step
SAMPLE_KERNELS = ("_sample_frame", "_sample_each", "_sample_close")
# the two tile launches a prefix sum of more than ONE_BLOCK_SCAN segments adds per step
# (the S45 has more), with their arguments: count, ptr, fill, totals / offsets arrays
TILE_LAUNCHES = [
    {"name": "_tile_totals", "args": [["array", 1, "int64"], ["int"], ["array", 1, "int64"]]},
    {"name": "_tile_pointers", "args": [["array", 1, "int64"], ["int"],
                                        *[["array", 1, "int64"]] * 3, ["bool"]]},
]  # fmt: skip


def _count_launches(steps: int = 4) -> list:
    """Under the simulator (this script run again with ``--count``): each launch of
    ``steps`` steps without a rebuild, its kernel's name and its arguments' kinds."""
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
    import _cuda_contact_check as check
    import numba.cuda.simulator.kernel as sim_kernel
    from numba.cuda.simulator.cudadrv.devicearray import FakeCUDAArray

    from labquake.solver.output.stations import StationSampler, build_stations

    launches = []
    call = sim_kernel.FakeCUDAKernel.__call__

    def counted(self, *args):
        if not self._device:
            kinds = []
            for a in args:
                if isinstance(a, (FakeCUDAArray, np.ndarray)):
                    kinds.append(["array", int(a.ndim), str(np.dtype(a.dtype))])
                elif isinstance(a, (bool, np.bool_)):
                    kinds.append(["bool"])
                elif isinstance(a, (int, np.integer)):
                    kinds.append(["int"])
                else:
                    kinds.append(["float"])
            launches.append({"name": self.fn.__name__, "args": kinds})
        return call(self, *args)

    sim_kernel.FakeCUDAKernel.__call__ = counted
    run = check._small_shear("cuda")
    sim, m = run.sim, run.model
    stations = build_stations(m, run.lower, run.upper, run.geometry["origin"], 0.0,
                              run.spec.grain_size)  # fmt: skip
    sim.sampler = StationSampler(stations, 1, float(m.period), 64, on_full=lambda: None)
    sim.run(2)
    rebuilds = sim.rebuilds
    launches.clear()
    sim.run(steps)
    if sim.rebuilds != rebuilds:
        raise RuntimeError("a rebuild within the counted steps: count again")
    return launches


class _Layout:
    def __init__(self, strides):
        self.strides_in_bytes = strides


class _DeviceArrayLike:
    """What numba-cuda's argument preparation reads of a device array, in the releases
    before and after its arguments went through ``cuda.core`` (no device needed)."""

    __cuda_memory__ = True

    def __init__(self, ndim: int, dtype: str):
        self.shape = (1000,) * ndim
        self.ndim = ndim
        self.size = 1000**ndim
        self.dtype = np.dtype(dtype)
        self.strides = tuple(self.dtype.itemsize for _ in range(ndim))
        self.device_ctypes_pointer = ctypes.c_void_p(4096)
        self.ptr = 4096
        self._layout = _Layout(self.strides)
        self._strided_memory_view_shim = self  # (the device array's view, itself here)
        self.stream = 0


def _prepared(launches: list):
    """The step's launches as numba types and values, and numba's preparation of them."""
    from numba.core import types
    from numba.cuda.dispatcher import _Kernel

    kernel = _Kernel.__new__(_Kernel)  # (the method reads only the kernel's extensions)
    kernel.extensions = []
    scalar = {"int": (types.int64, 7), "float": (types.float64, 0.5),
              "bool": (types.boolean, True)}  # fmt: skip
    typed = []
    for launch in launches:
        for kind in launch["args"]:
            if kind[0] == "array":
                ty = types.Array(getattr(types, kind[2]), kind[1], "C")
                typed.append((ty, _DeviceArrayLike(kind[1], kind[2])))
            else:
                typed.append(scalar[kind[0]])

    try:  # (numba-cuda on cuda.core: a launch configuration object at every launch)
        from numba.cuda.dispatcher import LaunchConfig

        LaunchConfig(grid=(1, 1, 1), block=(128, 1, 1), shmem_size=0, is_cooperative=False)
    except (ImportError, TypeError):
        LaunchConfig = None
    n_launches = len(launches)

    def prepare():
        retr, values = [], []
        for ty, value in typed:
            kernel._prepare_args(ty, value, 0, retr, values)
        if LaunchConfig is not None:
            for _ in range(n_launches):
                LaunchConfig(grid=(64, 1, 1), block=(128, 1, 1), shmem_size=0,
                             is_cooperative=False)  # fmt: skip
        return values

    return prepare


class _NoKernel:
    """A kernel whose launch does nothing: what :class:`Launcher` adds to a launch."""

    def __getitem__(self, config):
        return lambda *args: None


def _launcher_bookkeeping(launches: list):
    """The same launches through a :class:`~labquake.solver.contact._cuda_launch.Launcher`
    whose entries are made already: its key, its lookup and its arrays' checks (the
    scalars' conversion and the driver's call not included)."""
    from labquake.solver.contact._cuda_launch import Launcher

    values = {"int": 7, "float": 0.5, "bool": True}
    calls = []
    for launch in launches:
        args = [_DeviceArrayLike(k[1], k[2]) if k[0] == "array" else values[k[0]]
                for k in launch["args"]]  # fmt: skip
        calls.append((_NoKernel(), 64, 128, args))
    launcher = Launcher()
    launcher._driver = None  # (the later launches through the kernel: a no-op here)
    for kernel, grid, block, args in calls:
        launcher(kernel, grid, block, *args)

    def run():
        for kernel, grid, block, args in calls:
            launcher(kernel, grid, block, *args)

    return run


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--count", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.count:
        print(json.dumps(_count_launches()))
        return {}
    proc = subprocess.run([sys.executable, __file__, "--count"], capture_output=True,
                          text=True, env={**os.environ, "NUMBA_ENABLE_CUDASIM": "1"},
                          check=False)  # fmt: skip
    if proc.returncode:
        raise SystemExit(proc.stderr[-3000:])
    launches = json.loads(proc.stdout.strip().splitlines()[-1])
    n_steps = 4
    step = [x for x in launches if x["name"] not in SAMPLE_KERNELS]
    sample = [x for x in launches if x["name"] in SAMPLE_KERNELS]

    from labquake.solver.scenes import load_scene
    from labquake.solver.tools.bench import _median_time

    def per_call(f, loops=200):  # (seconds per call of f, a median over the repeats)
        return _median_time(lambda: [f() for _ in range(loops)], args.repeats) / loops

    scene = load_scene("sawcut-S45")
    every = max(1, round((scene.output_interval or 100 * scene.time_step) / scene.time_step))
    s45_steps = scene.t_end / scene.time_step
    t_step = per_call(_prepared(step)) / n_steps
    t_tiles = per_call(_prepared(TILE_LAUNCHES))
    t_sample = per_call(_prepared(sample)) / n_steps
    arrays = [sum(k[0] == "array" for x in launches for k in x["args"]) / n_steps
              for launches in (step, TILE_LAUNCHES, sample)]  # fmt: skip
    t_kept = per_call(_launcher_bookkeeping(step)) / n_steps
    rows = []
    for name, tiles, k in (("small shear, a sample every step", 0, 1),
                           (f"S45 (tiled sums, a sample every {every} steps)", 1, every)):
        n_arrays = arrays[0] + tiles * n_steps * arrays[1] + arrays[2] / k
        t = t_step + tiles * t_tiles + t_sample / k
        rows.append({
            "case": name,
            "launches_per_step": (len(step) + len(sample) / k) / n_steps + 2 * tiles,
            "array_args_per_step": n_arrays, "prepare_seconds_per_step": t,
            "seconds_per_array_arg": t / n_arrays,
        })  # fmt: skip
    s45 = rows[-1]
    s45["s45_floor_hours"] = s45["prepare_seconds_per_step"] * s45_steps / 3600.0
    s45["kept_seconds_per_step"] = t_kept
    print(f"numba-cuda's argument preparation on this host ({os.cpu_count()} CPUs), "
          f"medians of {args.repeats}")  # fmt: skip
    print(f"{'case':46s} {'launches':>9} {'arrays':>7} {'us/step':>8} {'us/array':>9}")
    for r in rows:
        print(f"{r['case']:46s} {r['launches_per_step']:9.1f} {r['array_args_per_step']:7.0f}"
              f" {1e6 * r['prepare_seconds_per_step']:8.0f}"
              f" {1e6 * r['seconds_per_array_arg']:9.2f}")  # fmt: skip
    print(f"S45: {s45_steps:.3g} steps at {scene.time_step:.2g} s: at least "
          f"{s45['s45_floor_hours']:.1f} h of the host's argument preparation alone "
          "(goal: the whole run <= 2 h)")  # fmt: skip
    print(f"kept arguments (labquake's Launcher): {1e6 * t_kept:.0f} us a step of its own "
          f"bookkeeping ({t_kept * s45_steps / 3600.0:.2f} h over the S45; the scalars' "
          "conversion and the driver's launch calls not included)")  # fmt: skip
    print(f"kept / prepared at every launch, same run: {t_kept / t_step:.3f}")
    return {"rows": rows}


if __name__ == "__main__":
    main()
