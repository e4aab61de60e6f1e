"""``labquake plot RUN.nc|events.csv [-o OUTDIR]``: write the figures of a run file or catalogue."""

from __future__ import annotations

from pathlib import Path

import numpy as np

RUN_SUFFIXES = (".nc", ".nc4", ".h5", ".hdf5")
CATALOG_SUFFIXES = (".csv", ".parquet", ".pq")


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
    p.add_argument("-o", "--outdir", default=".", help="folder for the PNG files [.]")
    p.add_argument("--events", default=None, help="catalogue to outline on a run's space-time plot")
    p.add_argument("--delta-m", type=float, default=0.1, help="magnitude bin width [0.1]")
    p.add_argument("--mc", type=float, default=None, help="completeness magnitude [max curvature]")
    p.add_argument("--dpi", type=int, default=120, help="resolution of the PNG files [120]")
    p.set_defaults(func=run_plot)


def run_plot(args) -> int:
    """Write the figures for ``args.path`` into ``args.outdir``; print one line per file."""
    path = Path(args.path)
    if not path.exists():
        raise FileNotFoundError(f"{str(path)!r} does not exist")
    # checked before any figure is drawn (a huge dpi asks for gigabytes of pixels)
    if not 10 <= args.dpi <= 1200:
        raise ValueError(f"--dpi is {args.dpi!r}; expected 10 to 1200 dots per inch")
    if args.mc is not None and not (np.isfinite(args.mc) and -10.0 <= args.mc <= 12.0):
        raise ValueError(f"--mc is {args.mc!r}; expected a magnitude between -10 and 12")
    if not (np.isfinite(args.delta_m) and 0 < args.delta_m <= 1.0):
        raise ValueError(f"--delta-m is {args.delta_m!r}; expected a bin width in (0, 1]")
    outdir = Path(args.outdir)
    outdir.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    if suffix in RUN_SUFFIXES:
        figures = _run_figures(path, args)
    elif suffix in CATALOG_SUFFIXES:
        figures = _catalog_figures(path, args)
    else:
        raise ValueError(
            f"cannot tell what {path.name!r} is from its suffix {suffix!r}; expected a run file "
            f"{RUN_SUFFIXES} or a catalogue {CATALOG_SUFFIXES}"
        )
    stem = path.stem.removesuffix(".events")
    for name, fig in figures:
        target = outdir / f"{stem}_{name}.png"
        fig.savefig(target, dpi=args.dpi)
        print(target)
    return 0


def _try(figures, name, build):
    """Add a figure, or report why this one cannot be drawn from the data at hand."""
    try:
        figures.append((name, build()))
    except (ValueError, KeyError) as exc:
        print(f"skipped {name}: {exc}")


def _run_figures(path, args):
    from labquake.data_schema import SchemaError, open_run, read_catalog

    from . import plots

    figures = []
    ds = open_run(path)
    events = read_catalog(args.events) if args.events else None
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
    if "shear_stress" not in ds:
        return None
    return ds["time"].values, np.nanmean(ds["shear_stress"].transpose("time", "x").values, axis=1)


def _catalog_figures(path, args):
    from labquake.data_schema import read_catalog

    from . import plots
    from .gutenberg_richter import bin_magnitudes
    from .omori import sequence_times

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
        rel = sequence_times(events, "aftershock")
        rel = rel[rel > 0]
        if rel.size:
            _try(figures, "omori", lambda: plots.plot_omori(rel, rel.min(), rel.max()))
    return figures
