"""The ``labquake`` command line.

Every command answers ``--help``, a bad argument value, a missing input file and an
output path that cannot be written within a fraction of a second: the parser and those
checks import only the standard library (the subpackages import their exports on first
use, ``labquake/_lazy.py``, and their command modules only the standard library at their
top), and a command imports NumPy, numba, xarray, ObsPy... (1.5-3 s) only once its
arguments have passed.
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

from labquake._paths import add_out_option, check_output_file, mkdir_error


def _check_output_folder(out: Path) -> None:
    """An output folder that is a file, cannot be made or is not writable is refused
    before any work (nothing is created here)."""
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is a file; expected a folder (or a new name)")
    error = mkdir_error(out)
    if error is not None:
        raise ValueError(f"cannot create the output folder {str(out)!r}: {error}")
    if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
        raise ValueError(f"output folder {str(out)!r} is not writable")


def _check_run(args) -> None:
    """``labquake run``'s arguments, in the order the pipelines check them."""
    if args.synthetic and args.t_end is not None:
        raise ValueError("--t-end applies to the simulated demo, not to --synthetic")
    if args.synthetic and args.device is not None:
        raise ValueError("--device applies to the simulated demo, not to --synthetic")
    if args.synthetic and args.set:
        raise ValueError("--set applies to the simulated demo's scene, not to --synthetic")
    if args.resume:
        given = [flag for flag, value in (("--synthetic", args.synthetic),
                                          ("--overwrite", args.overwrite),
                                          ("--seed", args.seed is not None),
                                          ("--t-end", args.t_end is not None),
                                          ("--set", bool(args.set)),
                                          ("--device", args.device is not None)) if value]
        if given:
            raise ValueError(f"--resume continues the run file in the folder with its own "
                             f"scene; {given[0]} does not apply to it")  # fmt: skip
    threshold = args.threshold
    if threshold is not None and not (math.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold is {threshold!r} m/s; expected a positive slip rate")
    if args.t_end is not None:  # the scene's own check of t_end (labquake.solver.scenes)
        if not math.isfinite(args.t_end):
            raise ValueError(f"scene key 't_end' is {args.t_end!r}; expected a finite number")
        if not args.t_end > 0:
            raise ValueError(f"scene key 't_end' is {args.t_end!r}; expected > 0")
    _check_output_folder(Path(args.out))


def _cmd_run(args) -> int:
    _check_run(args)
    from labquake import pipeline

    if args.synthetic:
        threshold = 0.05 if args.threshold is None else args.threshold
        summary = pipeline.run_default(args.out, threshold=threshold, seed=args.seed,
                                       overwrite=args.overwrite)  # fmt: skip
        print(pipeline.format_summary(summary))
        return 0
    if args.resume:
        summary = pipeline.resume_demo(args.out, threshold=args.threshold,
                                       progress=not args.quiet)  # fmt: skip
        print(pipeline.format_demo_summary(summary))
        return 0
    from labquake.solver.tools.cli import _parse_set

    overrides = _parse_set(args.set)
    if args.device is not None:
        overrides["device"] = args.device
    if overrides.get("device") == "cuda":
        from labquake.solver.tools.cli import check_cuda

        check_cuda()
    summary = pipeline.run_demo(args.out, threshold=args.threshold, seed=args.seed,
                                t_end=args.t_end, progress=not args.quiet,
                                overwrite=args.overwrite, overrides=overrides)  # fmt: skip
    print(pipeline.format_demo_summary(summary))
    return 0


def _detect_output(args) -> Path:
    return Path(args.output) if args.output else Path(args.run).with_suffix(".events.csv")


def _check_detect(args) -> None:
    """``labquake detect``'s arguments (the messages of ``detect_events``' own checks), its
    run file and where its catalogue goes."""
    threshold, off = args.threshold, args.threshold_off
    if threshold is not None and not (math.isfinite(threshold) and threshold > 0):
        raise ValueError(f"threshold must be a positive finite slip rate [m/s]; got {threshold!r}")
    if off is not None:
        if threshold is None and not (math.isfinite(off) and off >= 0):
            raise ValueError(f"threshold_off must be a finite slip rate >= 0 [m/s]; got {off!r}")
        if threshold is not None and not (math.isfinite(off) and 0 <= off <= threshold):
            raise ValueError(f"threshold_off must satisfy 0 <= threshold_off <= threshold="
                             f"{threshold!r} [m/s]; got {off!r}")  # fmt: skip
    for name in ("merge_samples", "merge_stations", "max_gap"):
        value = getattr(args, name)
        if value is not None and value < 0:
            raise ValueError(f"{name} must be a non-negative integer; got {value!r}")
    for name in ("min_samples", "min_stations", "stress_window", "block_rows"):
        value = getattr(args, name)
        if value is not None and value < 1:
            raise ValueError(f"{name} must be a positive integer; got {value!r}")
    for name in ("min_duration", "min_extent"):
        value = getattr(args, name)
        if value is not None and not (math.isfinite(value) and value >= 0):
            raise ValueError(f"{name} must be a non-negative number (SI); got {value!r}")
    run = Path(args.run)
    if not run.exists():
        raise FileNotFoundError(f"run file {str(run)!r} does not exist")
    if run.is_dir():
        raise ValueError(f"run file {str(run)!r} is a folder; expected a netCDF-4 file")
    out = _detect_output(args)
    check_output_file(out, overwrite=args.overwrite, inputs=(run,))
    fmt = out.suffix.lstrip(".").lower()
    if fmt not in ("csv", "parquet", "pq", "parq"):
        raise ValueError(f"-o {str(out)!r}: catalogue format {fmt!r} is not supported; expected "
                         "a .csv or .parquet file (labquake export writes QuakeML)")  # fmt: skip


def _cmd_detect(args) -> int:
    _check_detect(args)
    from labquake.data_schema import write_catalog

    given = {
        "merge_samples": args.merge_samples,
        "merge_stations": args.merge_stations,
        "min_duration": args.min_duration,
        "min_extent": args.min_extent,
        "max_gap": args.max_gap,
        "min_samples": args.min_samples,
        "min_stations": args.min_stations,
        "connectivity": args.connectivity,
        "stress_window": args.stress_window,
    }
    options = {k: v for k, v in given.items() if v is not None}
    if args.block_rows is not None:
        options["block_rows"] = args.block_rows  # 0 or less is refused, not ignored
        options["progress"] = sys.stderr.isatty()
    if args.threshold is None:
        # the catalogue step of labquake run: loading stage, thresholds from the loading
        # velocity and the noise floor, events of >= 3 samples and 3 stations
        from labquake.catalog import catalogue_run

        events = catalogue_run(Path(args.run), threshold_off=args.threshold_off, cluster=False,
                               **options)  # fmt: skip
        start = events.attrs["detection_start"]
        where = (f"from t = {start:.4g} s" if start != float("inf")
                 else "the run ends before its loading stage: nothing to search")  # fmt: skip
        print(f"threshold {events.attrs['threshold']:.4g} m/s ({events.attrs['detection_rule']}"
              f"), {where}", file=sys.stderr)
    else:
        from labquake.catalog import detect_events

        events = detect_events(Path(args.run), args.threshold, args.threshold_off, **options)
    from labquake.catalog import describe_flags

    # (with --threshold every sample is searched: events of the isotropic stage are counted)
    flags = describe_flags(events, _loading_start(Path(args.run)))
    out = _detect_output(args)
    write_catalog(events, out, overwrite=args.overwrite)  # (not one written there since)
    missing = int(events.attrs.get("missing_samples", 0))
    if missing:
        flags += ("; " if flags else "") + (
            f"{missing} station-samples without data (NaN runs longer than max_gap = "
            f"{events.attrs.get('max_gap')} samples) were not searched"
        )
    print(f"{len(events)} events -> {out}" + (f"; {flags}" if flags else ""))
    peak = events.attrs.get("record_peak_slip_rate")
    if len(events) == 0 and peak is not None and peak < events.attrs["threshold"]:
        print(f"no sample reached the threshold: the fastest slip rate searched is {peak:.4g} "
              f"m/s, below {events.attrs['threshold']:.4g} m/s"
              + (" (--threshold: try a lower one)" if args.threshold is not None else ""),
              file=sys.stderr)  # fmt: skip
    return 0


def _loading_start(run: Path) -> float | None:
    """When the run's loading stage starts [s] (None: it has no staged history)."""
    from labquake.catalog import loading_start
    from labquake.data_schema import open_run
    from labquake.data_schema.errors import MissingGroupError

    try:  # (no history: no loading stage known; a broken one is an error)
        history = open_run(run, group="history")
    except MissingGroupError:
        return None
    try:
        return loading_start(history)
    finally:
        history.close()


class _Parser(argparse.ArgumentParser):
    """argparse's parser, which reads ``-1e-6`` as a number, not an option: it knows
    ``-1`` and ``-0.5`` but not a negative number in exponent notation, and refused
    ``--t-end -1e-6`` with "expected one argument" instead of the value's own error."""

    _NUMBER = __import__("re").compile(r"^-(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?$")

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = self._NUMBER


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The console script's parser: every subcommand, or with a known ``command`` only
    the subpackage module that defines it (none for ``run`` and ``detect``).  Those
    modules import only the standard library at their top, and the subpackages import
    their exports on first use (``labquake/_lazy.py``), so that neither ``labquake
    simulate`` nor ``labquake --help`` imports ObsPy, SciPy's statistics, numba or xarray
    first."""
    parser = _Parser(
        prog="labquake",
        description="Laboratory-earthquake simulation and cataloguing of simulated faults.",
    )
    from labquake import __version__

    parser.add_argument("--version", action="version", version=f"labquake {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser(
        "run",
        help="simulate the embedded demo fault and catalogue it",
        description="Simulate the embedded demo scene (a reduced sawcut in the triaxial "
        "press, docs/fault.md) into a run file, detect, measure and cluster its slip events, "
        "write the catalogue (CSV, QuakeML), its statistics and figures, and print a summary. "
        "With --synthetic: the same on a synthetic rupture sequence with known truth.",
    )
    add_out_option(
        p, "out", default="labquake-run", metavar="DIR", help="output folder [labquake-run]"
    )
    p.add_argument("--threshold", type=float, default=None,
                   help="slip-rate threshold [m/s] (default: the larger of 5 x the loading "
                   "velocity and the noise floor + 6 sigma; 0.05 with --synthetic)")  # fmt: skip
    p.add_argument("--seed", type=int, default=None, help="override the scene seed")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the outputs of an earlier run in the folder (refused without)")
    p.add_argument("--t-end", type=float, default=None, help="end of the demo run [s]")
    p.add_argument("--set", action="append", metavar="KEY=VALUE",
                   help="override a key of the demo scene (repeatable), e.g. --set "
                   "grain_size=25e-6; labquake simulate --help lists the keys")  # fmt: skip
    p.add_argument("--device", choices=("cpu", "cuda"), default=None,
                   help="where the demo's time loop runs (cuda: labquake[gpu])")  # fmt: skip
    p.add_argument("--resume", action="store_true",
                   help="go on with an interrupted run in the folder: continue its run "
                   "file from its checkpoint (or take it where complete), then catalogue "
                   "it")  # fmt: skip
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or lines")
    p.add_argument(
        "--synthetic",
        action="store_true",
        help="the synthetic ground-truth sequence (the catalogue's test) instead of the "
        "simulated demo",
    )
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser(
        "detect",
        help="detect slip events in a run file",
        description="Space-time detection of slip events (hysteresis on slip rate) in a run "
        "file; writes the catalogue as CSV (or Parquet by suffix) with units.",
    )
    p.add_argument("run", help="run file (netCDF-4)")
    p.add_argument("--threshold", type=float, default=None,
                   help="start threshold [m/s] (default: as labquake run, the larger of 5 x "
                   "the loading velocity and the noise floor + 6 sigma, in the loading stage, "
                   "events of >= 3 samples and 3 stations, stress drops over 2 us each side; "
                   "with a threshold, the options below default to detect_events' own)")
    p.add_argument("--threshold-off", type=float, default=None, help="grow threshold [m/s]")
    p.add_argument("--merge-samples", type=int, default=None, help="merge gaps up to N samples")
    p.add_argument("--merge-stations", type=int, default=None,
                   help="merge gaps up to N stations")  # fmt: skip
    p.add_argument("--min-duration", type=float, default=None, help="minimum duration [s]")
    p.add_argument("--min-extent", type=float, default=None, help="minimum extent [m]")
    p.add_argument("--max-gap", type=int, default=None, help="fill NaN runs up to N samples [1]")
    p.add_argument("--min-samples", type=int, default=None, help="minimum samples per event")
    p.add_argument("--min-stations", type=int, default=None, help="minimum stations per event")
    p.add_argument(
        "--connectivity", type=int, choices=(1, 2), default=None,
        help="2: samples touching by an edge or a corner are connected; 1: edges only [2]",
    )  # fmt: skip
    p.add_argument("--stress-window", type=int, default=None,
                   help="samples averaged each side of an event for its stress drop")  # fmt: skip
    p.add_argument("--block-rows", type=int, default=None, help="chunked mode: rows per block")
    add_out_option(
        p,
        "output",
        "--output",
        default=None,
        metavar="FILE",
        help="catalogue path [RUN.events.csv]",
    )
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing catalogue file (refused without)")  # fmt: skip
    p.set_defaults(func=_cmd_detect)

    _add_optional_commands(sub, command)
    return parser


def _add_optional_commands(sub, command: str | None = None) -> None:
    """Subcommands registered by the subpackages (each module exposes add_*_parser); with
    ``command``, only the module that registers it."""
    import importlib

    for module, names, commands in _REGISTRY:
        if command in _KNOWN_COMMANDS and command not in commands:
            continue
        try:
            mod = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            continue
        for name in names:
            getattr(mod, name)(sub)


# (module, registration functions, the subcommands they add) of the subpackages
_REGISTRY: list[tuple[str, tuple[str, ...], tuple[str, ...]]] = [
    ("labquake.catalog._cli_families", ("add_cluster_parser", "add_export_parser"),
     ("cluster", "export")),
    ("labquake.stats._cli", ("add_plot_parser",), ("plot",)),
    ("labquake.solver.tools.cli", ("add_simulate_parser", "add_bench_parser"),
     ("simulate", "bench")),
    ("labquake.report", ("add_report_parser",), ("report",)),
    ("labquake.sweep", ("add_sweep_parser",), ("sweep",)),
]  # fmt: skip
# the commands this module defines, then the subpackages'
_KNOWN_COMMANDS = {"run", "detect"} | {c for _, _, commands in _REGISTRY for c in commands}
def _check_report(args) -> None:
    """``labquake report``'s arguments, before labquake.report imports matplotlib (the
    checks of run_report and report, in their order)."""
    events = args.events
    if events is not None and len(events) != len(args.runs):
        raise ValueError(f"--events names {len(events)} catalogues for {len(args.runs)} "
                         "run files; give one per run ('-' to detect)")  # fmt: skip
    if args.threshold is not None and not (math.isfinite(args.threshold) and args.threshold > 0):
        raise ValueError(f"--threshold is {args.threshold!r}; expected a positive slip rate")
    if not 10 <= args.dpi <= 1200:
        raise ValueError(f"--dpi is {args.dpi!r}; expected 10 to 1200 dots per inch")
    for run in map(Path, args.runs):
        if not run.exists():
            raise FileNotFoundError(f"run file {str(run)!r} does not exist")
    for catalogue in events or ():
        if catalogue != "-" and not Path(catalogue).exists():
            raise FileNotFoundError(f"catalogue {catalogue!r} does not exist")
    _check_output_folder(Path(args.out))


def _check_sweep(args) -> None:
    """``labquake sweep``'s campaign file and output folder, before the scenes are checked
    (which imports the solver)."""
    campaign = Path(args.campaign)
    if not campaign.is_file():
        raise FileNotFoundError(f"campaign file {str(campaign)!r} does not exist")
    _check_output_folder(Path(args.out).resolve())


# checks of the commands whose functions do not check their arguments before their imports
_CHECKS = {"report": _check_report, "sweep": _check_sweep}


def _subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The parser of ``command`` (the top level's where there is none)."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices.get(command, parser)
    return parser


def _resume_hint(args, read_status: bool = True) -> str:
    """How to go on after an interrupted ``labquake run`` or ``labquake simulate``: resume
    the run file where its checkpoint is there (not where its status, read unless
    ``read_status`` is False, says it is complete), else that nothing resumable was
    written."""
    if args.command == "run":
        if getattr(args, "synthetic", False):
            return ""
        run = Path(args.out) / "run.nc"
    elif args.command == "simulate":
        out = getattr(args, "output", None) or getattr(args, "resume", None)
        if not out:
            return ""
        run = Path(out)
    else:
        return ""
    if not (run.is_file() and run.with_name(run.stem + ".checkpoint.h5").is_file()):
        return f"; nothing resumable was written (no checkpoint beside {str(run)!r})"
    if read_status:
        from labquake._folders import _run_status

        if _run_status(run) == "complete":
            if args.command == "run":  # (interrupted while cataloguing or drawing)
                return (f"; the run file {str(run)!r} is complete: `labquake run -o "
                        f"{Path(args.out)} --resume` catalogues it")  # fmt: skip
            return f"; the run file {str(run)!r} is complete"
    if args.command == "run":
        return f"; `labquake run -o {Path(args.out)} --resume` continues it"
    return f"; `labquake simulate --resume {run}` continues it"


# the commands whose Ctrl-C labquake._interrupt keeps out of numba's compiler callbacks
_INTERRUPTIBLE = ("run", "simulate")


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--version"]:
        # answered before the subcommands import numba, ObsPy and xarray (4 s cold)
        from labquake import __version__

        print(f"labquake {__version__}")
        return 0
    # the parser of the command named first only, not every one's; --help and the rest
    # build the whole parser.  Neither imports a subpackage (`labquake cluster --help` and
    # `labquake cluster missing.csv` 0.1 s instead of 2): the commands check their
    # arguments, files and output paths (_CHECKS for those that do not) before they do
    parser = build_parser(argv[0] if argv else None)
    args, extra = parser.parse_known_args(argv)
    if extra:  # said by the command's parser, with its usage, not the top level's
        _subparser(parser, args.command).error(f"unrecognized arguments: {' '.join(extra)}")
    from contextlib import nullcontext

    from labquake._interrupt import interrupts

    def interrupted(read_status=True):
        return f"labquake {args.command}: interrupted{_resume_hint(args, read_status)}"

    guard = (interrupts(args.command, lambda: interrupted(read_status=False))
             if args.command in _INTERRUPTIBLE else nullcontext())  # fmt: skip
    try:
        with guard:
            check = _CHECKS.get(args.command)
            if check is not None:
                check(args)
            return args.func(args)
    except KeyboardInterrupt:
        print(interrupted(), file=sys.stderr)
        return 130
    except (ValueError, FileNotFoundError, FileExistsError, ModuleNotFoundError) as exc:
        # (the schema's SchemaError is a ValueError)
        print(f"labquake {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
