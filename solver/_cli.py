"""``labquake simulate SCENE -o RUN.nc [--set key=value ...]`` (registered by labquake.cli)."""

from __future__ import annotations

import argparse
import sys
import tomllib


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


def _run(args) -> int:
    from .scenes import load_scene
    from .simulate import simulate

    scene = load_scene(args.scene, **_parse_set(args.set))
    try:
        path = simulate(scene, args.output, progress=not args.quiet, overwrite=args.overwrite)
    except FileExistsError as exc:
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
        "demo) or a scene TOML file.",
    )
    p.add_argument("scene", help="bundled scene name or path to a scene TOML file")
    p.add_argument("-o", "--output", required=True, help="run file to write (.nc)")
    p.add_argument(
        "--set",
        action="append",
        metavar="KEY=VALUE",
        help="override a scene key (repeatable), e.g. --set sigma3=120e6",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.add_argument("--overwrite", action="store_true",
                   help="replace a complete run file at the output path")  # fmt: skip
    p.set_defaults(func=_run)
    return p
