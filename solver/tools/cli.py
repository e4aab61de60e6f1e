"""``labquake simulate SCENE -o RUN.nc [--set key=value ...]`` and ``labquake bench``
(registered by labquake.cli).

This module imports only the standard library at its top (the console script loads it
without ``labquake.solver``'s ``__init__``, which imports numba and xarray): ``simulate``
checks its scene name, ``--set`` syntax, run files and output path first, then imports
the solver, which checks the scene's keys and values.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import tomllib
from pathlib import Path

from labquake._paths import add_out_option, mkdir_error, run_file_lock

# the bundled scenes' TOML files (labquake.solver.scenes, beside this package)
_SCENES = Path(__file__).resolve().parents[1] / "scenes"


def _parse_set(items):
    """``["sigma3=40e6", 'name="x"']`` -> dict, values read as TOML (bare words as strings)."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"--set {item!r}: expected key=value")
        key, value = item.split("=", 1)
        key = key.strip()
        try:
            out[key] = tomllib.loads(f"v = {value.strip()}")["v"]
        except tomllib.TOMLDecodeError:
            out[key] = value.strip()
    return out


def _bundled_scenes() -> list[str] | None:
    """Names of the bundled scenes, from their files (None where they cannot be listed)."""
    try:
        return sorted(p.name[:-5] for p in _SCENES.iterdir() if p.name.endswith(".toml"))
    except OSError:
        return None


def _check_scene(name: str) -> None:
    """A bundled scene's name or a file (load_scene's first check, with its message)."""
    bundled = _bundled_scenes()
    if bundled is None or name in bundled or Path(name).is_file():
        return
    import difflib

    near = difflib.get_close_matches(name, bundled, n=1, cutoff=0.0)
    raise ValueError(f"scene {name!r} is neither a bundled scene {bundled} nor a file"
                     + (f"; did you mean {near[0]!r}?" if near else ""))  # fmt: skip


def check_cuda() -> None:
    """``ValueError`` unless numba finds a CUDA device (or its simulator is selected)."""
    if os.environ.get("NUMBA_ENABLE_CUDASIM") == "1":
        return
    from numba import cuda

    if not cuda.is_available():
        raise ValueError(
            "device is 'cuda' but numba finds no CUDA device (install labquake[gpu] on a "
            "machine with an NVIDIA GPU)"
        )


def _check_simulate(args) -> None:
    """``labquake simulate``'s arguments, scene name, run file and output path, with the
    solver's messages, before it is imported (it checks the scene's keys and values)."""
    stop = args.stop_at
    if stop is not None and not (math.isfinite(stop) and stop > 0):
        raise ValueError(f"--stop-at is {stop!r}; expected a simulated time > 0 [s]")
    if args.resume is not None:
        if args.scene is not None or args.set or args.device is not None:
            raise ValueError("--resume continues a run file's own scene: give no SCENE, "
                             "no --set and no --device")  # fmt: skip
        if args.output is not None or args.overwrite:
            raise ValueError("--resume continues the run file it names, in place: give no "
                             "-o and no --overwrite")  # fmt: skip
        if not Path(args.resume).is_file():
            raise FileNotFoundError(f"run file {str(args.resume)!r} does not exist: nothing "
                                    "to resume")  # fmt: skip
        run_file_lock(args.resume).check()  # (simulate takes the lock itself)
        return
    if args.scene is None or args.output is None:
        raise ValueError("expected SCENE and -o RUN.nc (or --resume RUN.nc)")
    sets = _parse_set(args.set)
    if args.device is not None and "device" in sets:
        raise ValueError("give the device once: --device or --set device=...")
    _check_scene(args.scene)
    out = Path(args.output)
    error = mkdir_error(out.parent)
    if error is not None:
        raise ValueError(f"cannot create the folder of {str(out)!r}: {error}")
    if out.is_dir():
        raise ValueError(f"output {str(out)!r} is a folder; expected a run file path")
    if out.parent.is_dir() and not os.access(out.parent, os.W_OK | os.X_OK):
        raise ValueError(f"cannot write {str(out)!r}: the folder {str(out.parent)!r} is not "
                         "writable")  # fmt: skip
    run_file_lock(out).check()


def _run(args) -> int:
    try:
        _check_simulate(args)
        from ..drivers.simulate import resume, simulate
        from ..scenes import load_scene

        if args.resume is not None:
            path = resume(args.resume, stop_at=args.stop_at, progress=not args.quiet)
        else:
            sets = _parse_set(args.set)
            if args.device is not None:
                sets["device"] = args.device
            scene = load_scene(args.scene, **sets)
            if getattr(scene, "device", "cpu") == "cuda":
                check_cuda()
            path = simulate(scene, args.output, progress=not args.quiet,
                            stop_at=args.stop_at, overwrite=args.overwrite)  # fmt: skip
    except (FileExistsError, FileNotFoundError, ValueError) as exc:
        print(f"labquake simulate: {exc}", file=sys.stderr)
        return 2
    print(path)
    return 0


def add_simulate_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``simulate`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "simulate",
        help="run a solver scene and write its run file",
        description="Run a bundled scene (triaxial, triaxial-small, sawcut-S45 ... sawcut-M180, "
        "demo, shear) or a scene TOML file.",
        epilog="First a line with the steps to go (t_end over the time step) and their "
        "projected wall time (from the demo's recorded cost per grain and step; said plainly "
        "over an hour), and on a cold numba cache one saying that the kernels compile. "
        "Progress: a bar on a terminal; otherwise (a batch job, output piped) a line on "
        "stderr every 30 s of wall time (simulated time and stage, steps/s, time left; events "
        "so far in a fault run) and a closing line; the environment variable "
        "LABQUAKE_LOG_INTERVAL=SECONDS changes the 30 s. With logging configured to show "
        "INFO, the lines go to the "
        "'labquake.solver' logger instead. Ctrl-C, at any moment, ends the run with exit "
        "status 130 and a line saying how to resume it. One writer per run file: while one "
        "holds RUN.nc.lock, a second (-o or --resume) is refused, told the holder's pid.",
    )
    p.add_argument("scene", nargs="?", help="bundled scene name or path to a scene TOML file")
    add_out_option(p, "output", "--output", metavar="RUN.nc", help="run file to write (.nc)")
    p.add_argument(
        "--resume",
        metavar="RUN.nc",
        help="continue a stopped, failed or killed run from its checkpoint",
    )
    p.add_argument("--stop-at", type=float, metavar="T",
                   help="checkpoint and stop at simulated time T [s]")  # fmt: skip
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scene key (repeatable), e.g. --set sigma3=120e6",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or lines")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a complete run file at the output path")  # fmt: skip
    p.add_argument("--device", choices=("cpu", "cuda"), default=None,
                   help="where the time loop runs (the scene key 'device'; cuda: numba-cuda, "
                        "labquake[gpu]; fault scenes)")  # fmt: skip
    p.set_defaults(func=_run)
    return p


def _bench(args) -> int:
    import json

    from .bench import format_bench, run_bench

    say = None if args.json else (lambda msg: print(f"... {msg}", file=sys.stderr, flush=True))
    if args.device == "cuda":
        from .bench import format_bench_device, run_bench_device

        try:
            result = run_bench_device(quick=args.quick, progress=say)
        except RuntimeError as exc:
            print(f"labquake bench: {exc}", file=sys.stderr)
            return 2
        if args.json:
            for key in ("device_step_seconds", "cpu_step_seconds", "speedup", "agreement"):
                result[key] = {str(k): v for k, v in result[key].items()}
            print(json.dumps(result, indent=2))
        else:
            print(format_bench_device(result))
        return 0
    result = run_bench(quick=args.quick, progress=say)
    if args.json:
        result["step_seconds"] = {str(k): v for k, v in result["step_seconds"].items()}
        print(json.dumps(result, indent=2))
    else:
        print(format_bench(result))
    return 0


def add_bench_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``bench`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "bench",
        help="measure the solver's speed on this machine",
        description="Contact updates per second beside a bare spring ceiling, cost per step "
        "against grain count, finite-element updates, memory per grain and the projected "
        "wall time of the full sawcut-S45, each beside its goal (medians, one thread).",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--quick", action="store_true",
                   help="1e3 and 1e4 grains only, no S45 (about a minute)")  # fmt: skip
    p.add_argument("--device", choices=("cpu", "cuda"), default="cpu",
                   help="cuda: the same step on the CUDA device beside the CPU's")  # fmt: skip
    p.set_defaults(func=_bench)
    return p
