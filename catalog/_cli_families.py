"""``labquake cluster`` and ``labquake export`` (registered by :mod:`labquake.cli`).

This module imports only the standard library at its top (the console script loads it
without ``labquake.catalog``'s ``__init__``, which imports numba, ObsPy and SciPy): a
command checks its arguments, input and output paths first, then imports what does the
work.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

from labquake._paths import add_out_option, check_output_file

_QUAKEML_SUFFIXES = (".xml", ".qml", ".quakeml")
_FORMATS = ("quakeml", "csv", "parquet")
# an ISO-8601 instant, as labquake.data_schema.ISO_INSTANT (a time_origin)
_ISO_INSTANT = re.compile(r"^(\d{4}-\d\d-\d\dT\d\d:\d\d:\d\d)(?:\.(\d+))?(Z|[+-]\d\d:?\d\d)?$")


def _format_of(path: Path, given: str | None = None) -> str:
    if given:
        return given
    suffix = path.suffix.lower()
    if suffix in _QUAKEML_SUFFIXES:
        return "quakeml"
    if suffix in (".csv",):
        return "csv"
    if suffix in (".parquet", ".pq", ".parq"):
        return "parquet"
    raise ValueError(
        f"cannot tell the catalogue format of {str(path)!r} from its suffix; expected .csv, "
        f".parquet or one of {_QUAKEML_SUFFIXES} (or give --format)"
    )


def _check_events_file(path: Path) -> str:
    """The format of an input catalogue that exists (else ``FileNotFoundError``)."""
    if not path.exists():
        raise FileNotFoundError(f"catalogue file {str(path)!r} does not exist")
    if path.is_dir():
        raise ValueError(f"catalogue file {str(path)!r} is a folder; expected a file")
    return _format_of(path)


def _check_number(option: str, value, low=None, high=None, low_open=False) -> None:
    """``value`` of ``option`` is finite (or None: not given) and within the bounds."""
    if value is None:
        return
    ok = math.isfinite(value)
    if ok and low is not None:
        ok = value > low if low_open else value >= low
    if ok and high is not None:
        ok = value <= high
    if not ok:
        if low is not None and high is not None:
            expected = f"{low} <= {option.lstrip('-')} <= {high}"
        elif low is not None:
            expected = f"a finite value {'>' if low_open else '>='} {low}"
        else:
            expected = "a finite number"
        raise ValueError(f"{option} is {value!r}; expected {expected}")


def read_events_file(path, command: str | None = None):
    """Read a catalogue from CSV, Parquet or QuakeML (by suffix), refusing duplicated
    event ids and events that end before they start (as ``read_catalog`` does) in QuakeML
    too; with ``command``, the readers' warnings (units converted, repeated events) are
    printed as ``labquake COMMAND: warning: ...`` lines on stderr."""
    import sys
    import warnings

    path = Path(path)
    with warnings.catch_warnings(record=command is not None) as caught:
        if command is not None:
            warnings.simplefilter("always")
        if _check_events_file(path) == "quakeml":
            from labquake.data_schema.catalog import check_rows, duplicate_events

            from .quakeml import read_quakeml

            events = read_quakeml(path)
            check_rows(events, where=f"{path.name}: ")
            repeated = duplicate_events(events)
            if repeated is not None:
                warnings.warn(f"{path.name}: {repeated}", UserWarning, stacklevel=2)
        else:
            from labquake.data_schema import read_catalog

            events = read_catalog(path)
    for w in caught or ():
        if issubclass(w.category, UserWarning):
            print(f"labquake {command}: warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    return events


def write_events_file(events, path, format: str | None = None, attrs=None,
                      overwrite: bool = True) -> Path:  # fmt: skip
    """Write a catalogue as CSV, Parquet (units kept) or validated QuakeML; without
    ``overwrite`` (a command's ``--overwrite`` not given) a file another writer put at
    ``path`` since the command checked it is not replaced."""
    path = Path(path)
    fmt = _format_of(path, format)
    if fmt == "quakeml":
        from .quakeml import write_quakeml

        return write_quakeml(events, path, attrs=attrs, overwrite=overwrite)
    from labquake.data_schema import write_catalog

    return write_catalog(events, path, format=fmt, overwrite=overwrite)


def _cluster_output(args) -> Path:
    return Path(args.output) if args.output else Path(args.events).with_suffix(".families.csv")


def _check_cluster(args) -> None:
    """``labquake cluster``'s input, options and output, before the catalogue is imported."""
    _check_events_file(Path(args.events))
    window = ("window_time", "window_space", "window_magnitude")
    if args.method == "window":
        for key in ("eta0", "r_min"):
            if getattr(args, key) is not None:
                raise ValueError(
                    f"--{key.replace('_', '-')} applies to the nearest-neighbour method"
                )
        missing = [f"--{k.replace('_', '-')}" for k in window if getattr(args, k) is None]
        if missing:
            raise ValueError(f"--method window needs {', '.join(missing)} (lab-scale windows "
                             "are not guessed)")  # fmt: skip
        _check_number("--window-time", args.window_time, 0, low_open=True)
        _check_number("--window-space", args.window_space, 0)
        _check_number("--window-magnitude", args.window_magnitude)
        _check_number("--time-exponent", args.time_exponent)
        _check_number("--space-exponent", args.space_exponent)
        _check_number("--foreshock-fraction", args.foreshock_fraction, 0)
    else:
        given = [k for k in window if getattr(args, k)]
        if given:
            raise ValueError(f"--{given[0].replace('_', '-')} needs --method window")
        _check_number("--eta0", args.eta0, 0, low_open=True)
        _check_number("--b", args.b, 0)
        _check_number("--d-f", args.d_f, 0, low_open=True)
        _check_number("--q", args.q, 0, 1)
        _check_number("--r-min", args.r_min, 0)
        _check_number("--fallback-nsigma", args.fallback_nsigma, 0)
    path = _cluster_output(args)
    check_output_file(path, overwrite=args.overwrite, inputs=(args.events,))
    _format_of(path)


# what to do about a QuakeML file validation refuses, in each command's words
_REWRITE_HINT = ("--rewrite-ids replaces them with valid smi:local/ ones (the originals kept "
                 "in <column>_original columns)")  # fmt: skip
_QUAKEML_HINTS = {
    "export": {"ids": f"{_REWRITE_HINT}; --no-validate writes them unchanged (not valid QuakeML)",
               "positions": "--no-validate writes the file anyway (not valid QuakeML)"},
    "cluster": {"ids": _REWRITE_HINT,
                "positions": "write the families as .csv or .parquet, then `labquake export "
                "--no-validate` writes them as QuakeML anyway (not valid QuakeML)"},
}  # fmt: skip


def _quakeml_refusal(exc, command: str) -> ValueError:
    """A :class:`~labquake.catalog.QuakeMLValidityError` as the one line of ``command``,
    with the command's options instead of the library's."""
    return ValueError(f"{exc.problem}; {_QUAKEML_HINTS[command][exc.kind]}")


def _rewrite_ids(events):
    """``rewrite_invalid_ids(events)`` and the line that says how many were rewritten
    (None: none)."""
    from .quakeml import rewrite_invalid_ids

    events = rewrite_invalid_ids(events)
    rewritten = events.attrs.pop("rewritten_ids")
    if not rewritten:
        return events, None
    were = "identifiers were" if rewritten > 1 else "identifier was"
    return events, (f"{rewritten} resource {were} not valid QuakeML: rewritten as "
                    "smi:local/..., the originals kept in <column>_original columns")  # fmt: skip


def _cmd_cluster(args) -> int:
    _check_cluster(args)
    from .cluster import DISTANCE_LABELS, WINDOW_OPTIONS, cluster_events

    events = read_events_file(args.events, "cluster")
    said = None
    if args.rewrite_ids:
        events, said = _rewrite_ids(events)
    path = _cluster_output(args)
    quakeml = _format_of(path) == "quakeml"
    if quakeml:  # what the validated QuakeML would refuse, before the clustering
        from ._quakeml_write import QuakeMLValidityError, refuse_invalid

        try:
            refuse_invalid(events)
        except QuakeMLValidityError as exc:
            raise _quakeml_refusal(exc, "cluster") from None
    options = {
        "method": args.method,
        "b": args.b,
        "d_f": args.d_f,
        "q": args.q,
        "distance": args.distance,
        "r_min": args.r_min,
        "eta0": args.eta0,
        "threshold_rule": args.threshold_rule,
        "fallback_nsigma": args.fallback_nsigma,
        "threshold_method": args.threshold_method,
    }
    if args.method == "window":  # (--eta0 and --r-min are refused with it, above)
        for key in ("eta0", "r_min", "b", "d_f", "q", "threshold_rule", "fallback_nsigma",
                    "threshold_method"):  # fmt: skip
            options.pop(key)
        for key in WINDOW_OPTIONS:
            value = getattr(args, key)
            if value is not None:
                options[key] = value
    out = cluster_events(events, **options)
    if quakeml:
        from .quakeml import QuakeMLValidityError

        try:
            write_events_file(out, path, overwrite=args.overwrite)
        except QuakeMLValidityError as exc:  # (the kept objects' identifiers, found here)
            raise _quakeml_refusal(exc, "cluster") from None
    else:
        write_events_file(out, path, overwrite=args.overwrite)
    if said is not None:
        print(said)
    roles = out["role"].value_counts().to_dict()
    n_fam = int((out["role"] == "mainshock").sum())
    info = out.attrs["clustering"]
    line = f"{len(out)} events, {n_fam} families"
    line += (
        " ("
        + ", ".join(
            f"{roles.get(r, 0)} {r}" for r in ("mainshock", "foreshock", "aftershock", "isolated")
        )
        + ")"
    )
    if "threshold" in info:
        th = info["threshold"]
        line += f"; eta0 = {info['eta0']:.4g} ({th['method']}"
        line += f": {th['reason']})" if th.get("reason") else ")"
    used, d_f = out.attrs["cluster_distance"], out.attrs["cluster_d_f"]
    line += f"; distance {used} ({DISTANCE_LABELS[used]}"
    line += ", chosen automatically)" if args.distance == "auto" else ")"
    line += f", d_f = {d_f:g}" if d_f is not None else ""
    print(f"{line} -> {path}")
    return 0


def _check_export(args) -> None:
    """``labquake export``'s options, input and output, before the catalogue is imported."""
    if args.no_validate and args.format != "quakeml":
        raise ValueError(f"--no-validate applies to --format quakeml ({args.format} files are "
                         "not validated)")  # fmt: skip
    _check_events_file(Path(args.events))
    origin = args.time_origin
    if args.format == "quakeml" and origin is not None and not _ISO_INSTANT.match(origin.strip()):
        raise ValueError(f"--time-origin is {origin!r}; expected an ISO-8601 instant like "
                         "'2024-01-01T00:00:00.5Z'")  # fmt: skip
    output = Path(args.output)
    check_output_file(output, overwrite=args.overwrite, inputs=(args.events,))
    try:
        named = _format_of(output)
    except ValueError:  # a suffix of no catalogue format: --format decides
        named = args.format
    if named != args.format:
        suffix = {"quakeml": ".xml", "csv": ".csv", "parquet": ".parquet"}[args.format]
        raise ValueError(f"-o {str(output)!r} has the suffix of a {_FORMAT_NAMES[named]} file, "
                         f"but --format {args.format} writes {_FORMAT_NAMES[args.format]}: "
                         f"name it {output.with_suffix(suffix).name!r}, or give --format "
                         f"{named}")  # fmt: skip


_FORMAT_NAMES = {"quakeml": "QuakeML", "csv": "CSV", "parquet": "Parquet"}


def _cmd_export(args) -> int:
    import sys
    import warnings

    _check_export(args)
    events = read_events_file(args.events, "export")
    said = None
    if args.rewrite_ids:
        events, said = _rewrite_ids(events)
    attrs = None
    if args.time_origin is not None:
        attrs = {**events.attrs, "time_origin": args.time_origin}
        attrs.pop("units", None)
    if attrs is not None:  # (the table's own attrs too: none keeps an older origin)
        events.attrs["time_origin"] = args.time_origin
    if args.format != "quakeml":
        path = write_events_file(events, args.output, format=args.format, attrs=attrs,
                                 overwrite=args.overwrite)  # fmt: skip
    else:
        from .quakeml import QuakeMLValidityError, write_quakeml

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                path = write_quakeml(events, Path(args.output), attrs=attrs,
                                     validate=not args.no_validate,
                                     overwrite=args.overwrite)  # fmt: skip
            except QuakeMLValidityError as exc:
                raise _quakeml_refusal(exc, "export") from None
        for w in caught:
            text = str(w.message).removeprefix("write_quakeml: ")
            print(f"labquake export: warning: {text}", file=sys.stderr)
    if said is not None:
        print(said)
    print(f"{len(events)} events -> {path} ({args.format})")
    return 0


def add_cluster_parser(subparsers) -> None:
    """Register ``labquake cluster EVENTS -o FAMILIES``."""
    p = subparsers.add_parser(
        "cluster",
        help="group events into foreshock-mainshock-aftershock families",
        description="Zaliapin-Ben-Zion nearest-neighbour families (threshold from "
        "Gaussian mixtures on log10 eta or (log10 T, log10 R) unless --eta0 is given) or "
        "magnitude-dependent space-time windows. Reads and writes CSV, Parquet or QuakeML "
        "(by suffix); QuakeML is validated, and a catalogue with resource identifiers the "
        "QuakeML schema refuses is refused before the clustering unless --rewrite-ids is "
        "given. See docs/families.md.",
    )
    p.add_argument("events", help="catalogue (.csv, .parquet or QuakeML .xml)")
    add_out_option(
        p, "output", "--output", default=None, metavar="FILE", help="output [EVENTS.families.csv]"
    )
    p.add_argument("--method", choices=("nearest-neighbour", "window"), default="nearest-neighbour")
    p.add_argument("--eta0", type=float, default=None, help="threshold eta0 [s m^d_f]")
    p.add_argument("--b", type=float, default=1.0, help="b-value in eta [1.0]")
    p.add_argument(
        "--d-f",
        dest="d_f",
        type=float,
        default=None,
        help="fractal dimension [1 along the fault, 1.6 epicentral, 2.2 hypocentral]",
    )
    p.add_argument("--q", type=float, default=0.5, help="T/R split of the magnitude term [0.5]")
    p.add_argument(
        "--distance",
        choices=("auto", "hypocentre", "rupture", "epicentral", "hypocentral"),
        default="auto",
        help="auto: epicentral (great-circle, sphere of 6371 km) when the catalogue has "
        "latitude/longitude, else hypocentre (along-fault x_hypo); hypocentral uses depth "
        "[auto]",
    )
    p.add_argument("--r-min", dest="r_min", type=float, default=None, help="distance floor [m]")
    p.add_argument("--threshold-rule", choices=("antimode", "bayes"), default="antimode")
    p.add_argument("--fallback-nsigma", type=float, default=2.0, help="unimodal fallback k [2]")
    p.add_argument(
        "--threshold-method",
        choices=("auto", "mixture1d", "mixture2d"),
        default="auto",
        help="eta0 estimate: auto (1-D antimode if clearly bimodal, else 2-D mixture in "
        "(log T, log R) checked against time-randomized copies), mixture1d (the previous "
        "default), mixture2d [auto]",
    )
    p.add_argument("--window-time", type=float, default=None, help="T0 [s] (window method)")
    p.add_argument("--window-space", type=float, default=None, help="L0 [m] (window method)")
    p.add_argument("--window-magnitude", type=float, default=None, help="m0 of T0 and L0")
    p.add_argument("--time-exponent", type=float, default=None, help="a_T [0.5]")
    p.add_argument("--space-exponent", type=float, default=None, help="a_L [0.5]")
    p.add_argument("--foreshock-fraction", type=float, default=None, help="f [1.0]")
    p.add_argument(
        "--rewrite-ids",
        action="store_true",
        help="replace resource identifiers that are not valid QuakeML (other tools' files "
        "have some: smi:orig2, smi://eu.emsc/unid) with smi:local/... ones, each original "
        "kept in a <column>_original column, as labquake export --rewrite-ids; without it a "
        "QuakeML output of such a catalogue is refused",
    )
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing output file (refused without)")  # fmt: skip
    p.set_defaults(func=_cmd_cluster)


def add_export_parser(subparsers) -> None:
    """Register ``labquake export EVENTS --format quakeml|csv|parquet -o OUT``."""
    p = subparsers.add_parser(
        "export",
        help="export a catalogue as QuakeML, CSV or Parquet",
        description="Write a catalogue as validated QuakeML 1.2 (every column kept in the "
        "labquake namespace), or as CSV/Parquet with units. A catalogue with resource "
        "identifiers the QuakeML schema refuses is refused unless --rewrite-ids or "
        "--no-validate says what to do with them.",
    )
    p.add_argument("events", help="catalogue (.csv, .parquet or QuakeML .xml)")
    p.add_argument("--format", choices=_FORMATS, required=True)
    add_out_option(p, "output", "--output", required=True, metavar="FILE", help="output file")
    p.add_argument(
        "--time-origin",
        default=None,
        help="ISO-8601 UTC instant of time 0 [from the catalogue, else 1970-01-01T00:00:00Z]",
    )
    p.add_argument(
        "--rewrite-ids",
        action="store_true",
        help="replace resource identifiers that are not valid QuakeML (other tools' files "
        "have some: smi:orig2, smi://eu.emsc/unid) with smi:local/... ones, each original "
        "kept in a <column>_original column",
    )
    p.add_argument(
        "--no-validate",
        action="store_true",
        help="QuakeML: write without checking against the QuakeML 1.2 schema; what it "
        "refuses (invalid identifiers, origins without position) is written unchanged, as "
        "ObsPy writes it, with a warning that counts it",
    )
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing output file (refused without)")  # fmt: skip
    p.set_defaults(func=_cmd_export)
