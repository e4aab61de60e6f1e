"""``labquake plot RUN.nc|events.csv [-o DIR]``: write the figures of a run file or catalogue.

This module imports only the standard library at its top (the console script loads it
without ``labquake.stats``' ``__init__``, which imports SciPy, pandas and xarray):
:func:`run_plot` checks its arguments and paths first, then imports what draws.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from labquake._paths import add_out_option, mkdir_error, replacing

RUN_SUFFIXES = (".nc", ".nc4", ".h5", ".hdf5")
CATALOG_SUFFIXES = (".csv", ".parquet", ".pq")
# the figures of each kind of input: STEM_<name>.png
RUN_FIGURES = ("slip_rate", "friction", "damage")
CATALOG_FIGURES = ("fmd", "scaling", "interevent", "omori")


def add_plot_parser(subparsers) -> None:
    """Register ``plot`` on an argparse subparsers object (sets ``func=run_plot``)."""
    p = subparsers.add_parser(
        "plot",
        help="write PNG figures of a run file or an event catalogue",
        description="Run file (netCDF-4): slip rate in space-time with events, friction "
        "against axial strain, damage profiles against time. Catalogue (CSV/Parquet): "
        "frequency-magnitude with the b-value fit, scaling relations, inter-event times and, "
        "for a clustered catalogue, the stacked Omori decay.",
    )
    p.add_argument("path", help="run file (.nc) or catalogue (.csv, .parquet)")
    add_out_option(
        p, "outdir", "--outdir", default=".", metavar="DIR", help="folder for the PNG files [.]"
    )
    p.add_argument("--events", default=None, help="catalogue to outline on a run's space-time plot")
    p.add_argument("--delta-m", type=float, default=0.1, help="magnitude bin width [0.1]")
    p.add_argument("--mc", type=float, default=None, help="completeness magnitude [max curvature]")
    p.add_argument("--dpi", type=int, default=120, help="resolution of the PNG files [120]")
    p.add_argument(
        "--omori-window", type=float, nargs=2, default=None, metavar=("START", "END"),
        help="window [s] of the stacked Omori fit, in time since the end of each family's "
        "first event [longest event duration .. last stacked time]",
    )  # fmt: skip
    p.add_argument("--overwrite", action="store_true",
                   help="replace figures of the same names in the folder (refused without)")
    p.set_defaults(func=run_plot)


def _check_plot(args) -> str:
    """The arguments of ``labquake plot``, its input and its output folder, checked before
    anything is imported or drawn; returns the input's suffix."""
    path = Path(args.path)
    if not path.exists():
        raise FileNotFoundError(f"{str(path)!r} does not exist")
    # checked before any figure is drawn (a huge dpi asks for gigabytes of pixels)
    if not 10 <= args.dpi <= 1200:
        raise ValueError(f"--dpi is {args.dpi!r}; expected 10 to 1200 dots per inch")
    if args.mc is not None and not (math.isfinite(args.mc) and -10.0 <= args.mc <= 12.0):
        raise ValueError(f"--mc is {args.mc!r}; expected a magnitude between -10 and 12")
    if not (math.isfinite(args.delta_m) and 0 < args.delta_m <= 1.0):
        raise ValueError(f"--delta-m is {args.delta_m!r}; expected a bin width in (0, 1]")
    window = getattr(args, "omori_window", None)
    if window is not None and not (all(map(math.isfinite, window)) and 0 <= window[0] < window[1]):
        raise ValueError(f"--omori-window is {window!r}; expected 0 <= START < END seconds")
    suffix = path.suffix.lower()
    if suffix not in RUN_SUFFIXES + CATALOG_SUFFIXES:
        raise ValueError(
            f"cannot tell what {path.name!r} is from its suffix {suffix!r}; expected a run file "
            f"{RUN_SUFFIXES} or a catalogue {CATALOG_SUFFIXES}"
        )
    if path.is_dir():
        raise ValueError(f"{str(path)!r} is a folder; expected a run file or a catalogue")
    events = getattr(args, "events", None)
    if suffix in RUN_SUFFIXES and events and not Path(events).exists():
        raise FileNotFoundError(f"catalogue file {str(events)!r} does not exist")
    outdir = Path(args.outdir)
    if outdir.exists() and not outdir.is_dir():
        raise ValueError(f"-o/--out {str(outdir)!r} is a file; expected a folder (or a new name)")
    error = mkdir_error(outdir)
    if error is not None:
        raise ValueError(f"cannot create the folder -o/--out {str(outdir)!r}: {error}")
    if outdir.is_dir() and not os.access(outdir, os.W_OK | os.X_OK):
        raise ValueError(f"-o/--out {str(outdir)!r} is not writable")
    if not getattr(args, "overwrite", False):
        there = [t for t in _targets(path, outdir, suffix) if t.exists()]
        if there:
            raise FileExistsError(
                f"-o/--out {str(outdir)!r} holds figures of these names already: "
                f"{', '.join(t.name for t in there)} (of another file with the stem "
                f"{_stem(path)!r}, or an earlier plot); pass --overwrite to replace them, or "
                "choose another folder (-o)"
            )
    return suffix


def _stem(path: Path) -> str:
    return path.stem.removesuffix(".events")


def _targets(path: Path, outdir: Path, suffix: str) -> list:
    """Every figure a plot of ``path`` can write."""
    names = RUN_FIGURES if suffix in RUN_SUFFIXES else CATALOG_FIGURES
    return [outdir / f"{_stem(path)}_{name}.png" for name in names]


def run_plot(args) -> int:
    """Write the figures for ``args.path`` into ``args.outdir``; print one line per file."""
    suffix = _check_plot(args)
    path, outdir = Path(args.path), Path(args.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    if suffix in RUN_SUFFIXES:
        figures = _run_figures(path, args)
    else:
        figures = _catalog_figures(path, args)
    for name, fig in figures:
        target = outdir / f"{_stem(path)}_{name}.png"
        with replacing(target) as tmp:  # (whole, then renamed into place)
            fig.savefig(tmp, dpi=args.dpi, format="png")
        print(target)
    return 0


def _try(figures, name, build):
    """Add a figure, or report why this one cannot be drawn from the data at hand."""
    try:
        figures.append((name, build()))
    except (ValueError, KeyError) as exc:
        print(f"skipped {name}: {exc}")


def _run_figures(path, args):
    from labquake.data_schema import (
        SchemaError,
        check_catalogue_of_run,
        open_run,
        read_catalog,
    )

    from . import plots

    figures = []
    ds = open_run(path)
    events = read_catalog(args.events) if args.events else None
    if events is not None:  # (another run's events would be drawn over this one's record)
        check_catalogue_of_run(ds, events, repr(str(args.events)), Path(path).name)
    _try(figures, "slip_rate", lambda: plots.plot_slip_rate_spacetime(ds, events))
    for group, name, build in (
        ("history", "friction", plots.plot_friction_strain),
        ("interface", "damage", lambda g: plots.plot_damage_profiles(g, shear_stress=_tau(ds))),
    ):
        try:
            data = open_run(path, group=group)
        except SchemaError as exc:
            print(f"skipped {name}: {exc}")
            continue
        _try(figures, name, lambda data=data, build=build: build(data))
    return figures


def _tau(ds):
    """Mean shear stress along the fault against time, when the run has it."""
    import numpy as np

    if "shear_stress" not in ds:
        return None
    return ds["time"].values, np.nanmean(ds["shear_stress"].transpose("time", "x").values, axis=1)


def _catalog_figures(path, args):
    import numpy as np

    from labquake.data_schema import read_catalog

    from . import plots
    from .gutenberg_richter import bin_magnitudes

    events = read_catalog(path)
    figures = []
    if "magnitude" in events.columns:
        m = events["magnitude"].to_numpy(float)
        binned = bin_magnitudes(m[np.isfinite(m)], args.delta_m)
        _try(
            figures, "fmd", lambda: plots.plot_frequency_magnitude(binned, args.delta_m, mc=args.mc)
        )
    _try(figures, "scaling", lambda: plots.plot_scaling(events))
    if "t_hypo" in events.columns:
        _try(figures, "interevent", lambda: plots.plot_interevent(events["t_hypo"].to_numpy(float)))
    if {"family_id", "role"} <= set(events.columns):
        _try(figures, "omori", lambda: _omori_figure(events, getattr(args, "omori_window", None)))
    return figures


def _stack_end(rel, k=10, p_gap=1e-3):
    """Last stacked time, stragglers left out: while the last event follows the one before it
    by a gap in ln t that the local event density (of the ``k`` events before) would leave
    with probability below ``p_gap``, it is dropped.  Such a straggler is an event of another
    sequence linked into a family (or a sequence cut off earlier), and would make the fit
    read the empty stretch before it as an exponential cut-off."""
    import numpy as np

    y = np.log(np.sort(rel))
    while y.size > 2 * k:
        spacing = (y[-2] - y[-2 - k]) / k
        if not (y[-1] - y[-2] > spacing * math.log(1.0 / p_gap)):
            break
        y = y[:-1]
    return float(math.exp(y[-1]))


def _omori_figure(events, window):
    """Omori decay of the families stacked: every member after its family's first event,
    in time since that event's end.  In a triggering model (and in the synthetic sequences)
    offspring follow Omori from their trigger, which is often not the family's largest event,
    so stacking on the mainshock mixes decays.  The default window starts after the longest
    rupture (earlier offspring overlap their trigger or each other in space-time and are
    missed or merged) and ends at the last stacked time, stragglers left out."""
    import numpy as np

    from . import plots
    from .omori import sequence_times

    origin = "t_end" if "t_end" in events.columns else "t_hypo"
    rel = sequence_times(events, reference="first", origin=origin)
    if window is None:
        start = float(np.nanmax(events["duration"])) if "duration" in events.columns else 0.0
        window = (start, _stack_end(rel[rel > start]) if np.any(rel > start) else start)
    start, end = window
    if not rel.size or not end > start:
        raise ValueError("no family member after its family's first event")
    n_families = int(events.loc[events["role"] != "isolated", "family_id"].nunique())
    return plots.plot_omori(rel, start, end, n_families=n_families,
                            since="end of each family's first event" if origin == "t_end"
                            else "each family's first event")  # fmt: skip
