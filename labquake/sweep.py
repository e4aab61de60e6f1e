"""``labquake sweep campaign.toml -o DIR``: a campaign of runs on Dask distributed.

A campaign file names a scene, overrides applied to every run and a grid whose product gives
the runs (and, optionally, a list of explicit runs and detection settings)::

    scene = "demo"            # a bundled scene or a path (relative to the campaign file)
    [overrides]               # applied to every run
    t_end = 2e-5
    [grid]                    # the product of these lists: here 3 x 2 = 6 runs
    sigma3 = [45e6, 90e6, 180e6]
    seed = [0, 1]

Every run is simulated (:func:`labquake.solver.simulate`) into ``DIR/runs/<run_id>/run.nc``
by a Dask worker, each worker one process with one thread; a run that is not complete
(killed, failed, interrupted) is resumed from its checkpoint by the next call, and a complete
one is not simulated again.  Each run's slip events are detected at 5 x its loading velocity,
clustered, written to ``DIR/runs/<run_id>/events.csv`` and measured; the client then writes
the combined catalogue (``DIR/catalog.csv``, ``DIR/catalog.xml``, a ``run_id`` column), the
table of runs (``DIR/summary.csv``) and the combined statistics (``DIR/statistics.csv``).

A campaign of triaxial runs (a calibration: the scene ``triaxial-small`` over σ3, say) has
no events: each run's peak strength goes to the summary, and the statistics give the
Mohr–Coulomb envelope of the peaks (:func:`labquake.stats.mohr_coulomb_fit`), all runs
pooled and for each value of each varying key.  Everything is described in
``docs/sweep.md``.

This module imports neither Dask nor the solver at import time (the command line builds
every subcommand's parser on each call); :func:`sweep` and the worker task import them.
"""

from __future__ import annotations

import argparse
import contextlib
import difflib
import functools
import hashlib
import itertools
import json
import logging
import math
import os
import re
import sys
import threading
import time
import tomllib
import uuid
from dataclasses import dataclass, field
from pathlib import Path

from labquake._paths import add_out_option, partial_path

__all__ = [
    "Campaign",
    "CampaignRun",
    "SweepResult",
    "add_sweep_parser",
    "load_campaign",
    "make_run_id",
    "run_task",
    "sweep",
]

CAMPAIGN_KEYS = ("scene", "name", "overrides", "grid", "runs", "detect")
DETECT_KEYS = ("threshold_factor", "threshold")
DEFAULT_THRESHOLD_FACTOR = 5.0  # x the run's loading velocity, as `labquake run`
logger = logging.getLogger(__name__)
RUN_ID_MAX = 120  # longer ids are cut and end with a hash of the whole id
_ID_CHAR = re.compile(r"[^A-Za-z0-9._=+\-]")
# columns of summary.csv after the run id, the scene and the overrides
SUMMARY_COLUMNS = (
    "status", "error", "action", "wall_time", "wall_time_total", "simulated_time",
    "n_events", "n_families", "b_value", "b_std", "mc", "magnitude_min", "magnitude_max",
    "threshold", "first_peak_friction", "broken_fraction", "run_file",
)  # fmt: skip
# the same for a campaign of triaxial runs: each run's peak strength (stats.peak_strength)
TRIAXIAL_COLUMNS = (
    "status", "error", "action", "wall_time", "wall_time_total", "simulated_time",
    "peak_differential_stress", "peak_sigma1", "peak_sigma3", "peak_reached",
    "axial_strain_at_peak", "volumetric_strain_at_peak", "broken_fraction", "run_file",
)  # fmt: skip


# -- the campaign file -------------------------------------------------------------------------
@dataclass(frozen=True)
class CampaignRun:
    """One run of a campaign: its id, its scene (name or path) and all its overrides."""

    run_id: str
    scene: str
    overrides: dict
    varying: dict  # the keys that tell this run from the others (its id is made of them)


@dataclass(frozen=True)
class Campaign:
    """A parsed and checked campaign file (:func:`load_campaign`)."""

    name: str
    runs: list
    threshold_factor: float = DEFAULT_THRESHOLD_FACTOR
    threshold: float | None = None  # [m/s]: a fixed threshold instead of the factor
    text: str = ""
    path: Path | None = None
    common: dict = field(default_factory=dict)  # the [overrides] table


def _where(path) -> str:
    return f"campaign {str(path)!r}" if path is not None else "campaign"


def _nearest(key, valid) -> str:
    near = difflib.get_close_matches(str(key), list(valid), n=1, cutoff=0.0)
    return f"; did you mean {near[0]!r}?" if near else ""


def _format_value(value) -> str:
    """A value as it appears in a run id: shortest readable form, exact for floats."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        short = f"{value:g}"
        return short if float(short) == value else repr(value)
    if isinstance(value, str):
        if value.endswith(".toml") or "/" in value or os.sep in value:
            return Path(value).stem  # a scene path: its file name
        return value
    return json.dumps(value, separators=(",", ":"), sort_keys=True, default=str)


def make_run_id(varying: dict) -> str:
    """The run id of a run from the keys that vary across the campaign, in file order.

    ``{"sigma3": 45e6, "seed": 0}`` -> ``"sigma3=4.5e+07_seed=0"``: ``key=value`` joined by
    ``_``; floats in ``%g`` form when that is exact, else their shortest round-trip repr;
    booleans ``true``/``false``; a scene path by its file stem; every character other than
    letters, digits and ``. _ = + -`` replaced by ``-``.  Ids longer than 120 characters
    are cut to 111 and end with ``~`` and 8 hex digits of the SHA-1 of the whole id.  A run
    with nothing varying (a campaign of one run) is ``"run"``.
    """
    if not varying:
        return "run"
    text = "_".join(f"{k}={_format_value(v)}" for k, v in varying.items())
    text = _ID_CHAR.sub("-", text)
    if len(text) > RUN_ID_MAX:
        digest = hashlib.sha1(text.encode()).hexdigest()[:8]
        text = f"{text[: RUN_ID_MAX - 9]}~{digest}"
    return text


def _check_scalar(value, where: str):
    if isinstance(value, dict | list):
        raise ValueError(f"{where} is {value!r}; expected a number, string or boolean")
    return value


def load_campaign(path_or_text, *, text: bool = False) -> Campaign:
    """Read and check a campaign file (or, with ``text=True``, campaign TOML text).

    Structure only: unknown keys and tables, a grid value that is not a non-empty list
    without repeats, a key given both in ``[overrides]`` and ``[grid]``, two runs with the
    same id are refused here with a ``ValueError`` that names the key; the scene keys and
    values themselves are checked by :func:`labquake.solver.load_scene` for every run (see
    :func:`resolve_scenes`) before any run starts.
    """
    if text:
        source, path = str(path_or_text), None
    else:
        path = Path(path_or_text)
        if not path.is_file():
            raise FileNotFoundError(f"campaign file {str(path)!r} does not exist")
        source = path.read_text(encoding="utf-8")
    where = _where(path)
    try:
        data = tomllib.loads(source)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"{where} is not valid TOML: {exc}") from None
    for key in data:
        if key not in CAMPAIGN_KEYS:
            raise ValueError(f"{where}: unknown key {key!r}; expected one of "
                             f"{list(CAMPAIGN_KEYS)}{_nearest(key, CAMPAIGN_KEYS)}")  # fmt: skip
    scene = data.get("scene")
    if not isinstance(scene, str) or not scene:
        got = "missing" if scene is None else repr(scene)
        raise ValueError(f"{where}: key 'scene' is {got}; expected a bundled scene name or a "
                         "path to a scene TOML file")  # fmt: skip
    name = data.get("name", path.stem if path is not None else "campaign")
    if not isinstance(name, str) or not name:
        raise ValueError(f"{where}: key 'name' is {name!r}; expected a non-empty string")
    tables = {}
    for key in ("overrides", "grid", "detect"):
        value = data.get(key, {})
        if not isinstance(value, dict):
            raise ValueError(f"{where}: {key!r} is {value!r}; expected a table [{key}]")
        tables[key] = value
    common = {k: _check_scalar(v, f"{where}: [overrides] key {k!r}")
              for k, v in tables["overrides"].items()}  # fmt: skip
    grid = {}
    for key, values in tables["grid"].items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"{where}: [grid] key {key!r} is {values!r}; expected a non-empty "
                             f"list of values, e.g. {key} = [1, 2]")  # fmt: skip
        for i, v in enumerate(values):
            _check_scalar(v, f"{where}: [grid] key {key!r}, item {i}")
        ids = [_format_value(v) for v in values]
        for i, j in itertools.combinations(range(len(values)), 2):
            a, b = values[i], values[j]
            # (equal values, 45000000 and 45e6 too; true is not 1)
            if isinstance(a, bool) == isinstance(b, bool) and a == b:
                raise ValueError(f"{where}: [grid] key {key!r} lists {a!r} more than once"
                                 + ("" if a is b or repr(a) == repr(b) else
                                    f" (items {i} and {j}, {a!r} and {b!r})"))  # fmt: skip
            if ids[i] == ids[j]:
                raise ValueError(f"{where}: [grid] key {key!r}: items {i} and {j} ({a!r} and "
                                 f"{b!r}) would both name their run {key}={ids[i]}; give "
                                 "values that differ in what names them (a scene file's "
                                 "stem)")  # fmt: skip
        if key in common:
            raise ValueError(f"{where}: key {key!r} is both in [overrides] and in [grid]; "
                             "give it in one of them")  # fmt: skip
        grid[key] = values
    explicit = data.get("runs", [{}])
    if (
        not isinstance(explicit, list)
        or not explicit
        or not all(isinstance(r, dict) for r in explicit)
    ):
        raise ValueError(f"{where}: 'runs' is {explicit!r}; expected an array of tables "
                         "[[runs]], each with the overrides of one run")  # fmt: skip
    for i, r in enumerate(explicit):
        for k, v in r.items():
            _check_scalar(v, f"{where}: [[runs]] {i} key {k!r}")
            if k in grid:
                raise ValueError(f"{where}: key {k!r} is both in [[runs]] {i} and in [grid]; "
                                 "give it in one of them")  # fmt: skip
    detect = tables["detect"]
    for key in detect:
        if key not in DETECT_KEYS:
            raise ValueError(f"{where}: unknown [detect] key {key!r}; expected one of "
                             f"{list(DETECT_KEYS)}{_nearest(key, DETECT_KEYS)}")  # fmt: skip
        v = detect[key]
        if (
            isinstance(v, bool)
            or not isinstance(v, int | float)
            or not (math.isfinite(v) and v > 0)
        ):
            raise ValueError(f"{where}: [detect] key {key!r} is {v!r}; expected a positive "
                             "number")  # fmt: skip
    if len(detect) > 1:
        raise ValueError(f"{where}: [detect] gives both 'threshold' [m/s] and "
                         "'threshold_factor' (x the loading velocity); give one")  # fmt: skip

    runs, seen = [], {}
    combos = list(itertools.product(*grid.values())) if grid else [()]
    for own in explicit:
        for combo in combos:
            overrides = {**common, **own, **dict(zip(grid, combo, strict=True))}
            scene_value = overrides.pop("scene", scene)
            if not isinstance(scene_value, str) or not scene_value:
                raise ValueError(f"{where}: a run's 'scene' is {scene_value!r}; expected a "
                                 "scene name or path")  # fmt: skip
            # the id: this run's own [[runs]] keys, then the grid's, in file order; an
            # integer given for a float key is that float (45000000 names the run as 45e6)
            ref = _scene_ref(scene_value, path)
            floats = _float_keys(ref)
            given = {**own, **dict(zip(grid, combo, strict=True))}
            varying = {k: float(v) if k in floats and type(v) is int else v
                       for k, v in given.items()}  # fmt: skip
            overrides = {**overrides, **{k: v for k, v in varying.items() if k in overrides}}
            run_id = make_run_id(varying)
            if run_id in seen:
                raise ValueError(f"{where}: two runs get the id {run_id!r} (overrides "
                                 f"{seen[run_id]} and {varying}); make their values differ "
                                 "in the id")  # fmt: skip
            seen[run_id] = varying
            runs.append(CampaignRun(run_id, ref, overrides, varying))
    if "threshold" in detect:
        factor, threshold = DEFAULT_THRESHOLD_FACTOR, float(detect["threshold"])
    else:
        factor, threshold = float(detect.get("threshold_factor", DEFAULT_THRESHOLD_FACTOR)), None
    return Campaign(name=name, runs=runs, threshold_factor=factor, threshold=threshold,
                    text=source, path=path, common=common)  # fmt: skip


@functools.lru_cache(maxsize=64)
def _float_keys(scene_ref: str) -> frozenset:
    """The float-typed keys of a run's scene (none where the scene does not load: the
    scene check that follows names why)."""
    from dataclasses import fields

    from labquake.solver.scenes import load_scene
    from labquake.solver.scenes._base import field_type

    try:
        cls = type(load_scene(scene_ref))
    except (ValueError, OSError):
        return frozenset()
    return frozenset(f.name for f in fields(cls) if field_type(f) is float)


def _scene_ref(scene: str, campaign_path) -> str:
    """A bundled scene name as is; a path relative to the campaign file's folder."""
    from labquake.solver.scenes import bundled_scenes

    if scene in bundled_scenes():
        return scene
    p = Path(scene)
    if not p.is_absolute() and campaign_path is not None:
        beside = Path(campaign_path).parent / p
        if beside.is_file():
            return str(beside.resolve())
    return str(p.resolve()) if p.is_file() else scene


def resolve_scenes(campaign: Campaign) -> dict:
    """``{run_id: scene}`` from :func:`labquake.solver.load_scene` for every run, before any
    run starts: an unknown key or a bad value is refused, naming the run, and so is a
    campaign that mixes fault scenes (the sawcut scenes and the periodic ``shear`` ones,
    which have slip events) with triaxial ones (which have a peak strength)."""
    from labquake.solver import load_scene
    from labquake.solver.experiments import FAULT_KINDS
    from labquake.solver.scenes import scene_to_toml

    where = _where(campaign.path)
    scenes, texts = {}, {}
    for run in campaign.runs:
        try:
            scene = load_scene(run.scene, **run.overrides)
        except (ValueError, TypeError) as exc:
            raise ValueError(f"{where}: run {run.run_id!r}: {exc}") from None
        kind = getattr(scene, "kind", "triaxial")
        if scenes and _is_triaxial(scene) != _is_triaxial(first := next(iter(scenes.values()))):
            kinds = " or ".join(map(repr, FAULT_KINDS))
            raise ValueError(
                f"{where}: run {run.run_id!r}: scene {run.scene!r} is a {kind} scene, run "
                f"{next(iter(scenes))!r}'s a {first.kind} one; a campaign runs fault scenes "
                f"(kind {kinds}: slip events) or triaxial ones (a peak strength), not both"
            )
        text = scene_to_toml(scene)
        if text in texts:
            raise ValueError(f"{where}: runs {texts[text]!r} and {run.run_id!r} resolve to the "
                             "same scene: one would simulate the other's run again, and the "
                             "statistics would count its events twice; give each run other "
                             "values (repeats of a scene differ in their seed)")  # fmt: skip
        texts[text] = run.run_id
        scenes[run.run_id] = scene
    if scenes and all(_is_triaxial(s) for s in scenes.values()):
        given = (campaign.threshold is not None
                 or campaign.threshold_factor != DEFAULT_THRESHOLD_FACTOR
                 or (campaign.text and "detect" in tomllib.loads(campaign.text)))  # fmt: skip
        if given:  # (its settings would do nothing)
            raise ValueError(f"{where}: [detect] sets the detection of slip events; a "
                             "campaign of triaxial runs has none (their peak strength is "
                             "measured): remove it")  # fmt: skip
    return scenes


# -- one run (a Dask task) ---------------------------------------------------------------------
def _is_triaxial(scene) -> bool:
    return getattr(scene, "kind", "triaxial") == "triaxial"


def _read_attrs(path: Path) -> dict | None:
    """Root attributes of a run file (text decoded); None when it cannot be read."""
    try:
        import h5py

        with h5py.File(path, "r") as f:
            return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in f.attrs.items()}
    except OSError:
        return None


def _toml_diff(a: str, b: str) -> list:
    da, db = tomllib.loads(a), tomllib.loads(b)
    return [k for k in sorted(set(da) | set(db)) if da.get(k) != db.get(k)]


# what a sweep writes beside its runs (and campaign.toml)
SWEEP_OUTPUTS = ("summary.csv", "catalog.csv", "catalog.xml", "statistics.csv", "report")


def _check_campaign(out: Path, campaign, overwrite: bool) -> bool:
    """The folder's campaign, where it has one, is this one (what it says, not its
    spelling), or ``overwrite``; returns whether the folder holds another campaign (which
    ``overwrite`` replaces)."""
    saved = out / "campaign.toml"
    if not saved.is_file():
        found = [name for name in SWEEP_OUTPUTS if (out / name).exists()]
        if found and not overwrite:
            raise FileExistsError(
                f"{str(out)!r} holds {found} but no campaign.toml: files a sweep would "
                "replace, made by something else; sweep into another folder, or pass "
                "--overwrite to replace them"
            )
        return bool(found)
    text = saved.read_text(encoding="utf-8")
    try:
        differs = _toml_diff(text, campaign.text)
    except tomllib.TOMLDecodeError:
        differs = ["(its campaign.toml is not TOML)"]
    if differs and not overwrite:
        raise ValueError(
            f"{str(out)!r} holds another campaign (its campaign.toml differs in {differs}): "
            "its summary, catalogue and report would be replaced by this one's; sweep into "
            "another folder, or pass --overwrite to make the folder this campaign's"
        )
    return bool(differs)


def _check_existing(run_dir: Path, config: str, run_id: str) -> None:
    """A run file already in the folder must be this run's (same resolved scene)."""
    attrs = _read_attrs(run_dir / "run.nc") if (run_dir / "run.nc").exists() else None
    if attrs is None or "config" not in attrs:
        return
    if attrs["config"] != config:
        keys = _toml_diff(attrs["config"], config)
        what = f"keys {keys} differ" if keys else "its scene text differs"
        raise ValueError(
            f"run {run_id!r}: {str(run_dir / 'run.nc')!r} was made from another scene ({what} "
            "from the campaign's); sweep into another folder, or delete that run's folder to "
            "run it anew"
        )


def _run_statistics(run_file: Path, events) -> dict:
    import numpy as np

    from labquake.data_schema import open_run
    from labquake.stats import friction_summary

    out = _event_statistics(events)
    with open_run(run_file, group="history") as history:
        out["simulated_time"] = float(history["time"].values[-1])
        out["first_peak_friction"] = friction_summary(history)[0]
        out["broken_fraction"] = float(np.asarray(history["broken_fraction"].values)[-1])
    return out


def _triaxial_statistics(run_file: Path) -> dict:
    """A triaxial run's peak strength (:func:`labquake.stats.peak_strength`; NaN, and the
    reason in ``error``, for a run that ended before its axial stage), its last time and
    broken fraction."""
    import numpy as np

    from labquake.data_schema import open_run
    from labquake.stats import peak_strength

    with open_run(run_file, group="history") as history:
        out = {"simulated_time": float(history["time"].values[-1]),
               "broken_fraction": float(np.asarray(history["broken_fraction"].values)[-1])}
        try:
            peak = peak_strength(history)
        except ValueError as exc:  # (a complete run without a peak: said, not failed)
            return {**out, "peak_reached": False, "error": f"no peak strength: {exc}"}
    return {
        **out, "peak_differential_stress": peak.differential_stress,
        "peak_sigma1": peak.sigma1, "peak_sigma3": peak.sigma3, "peak_reached": peak.reached,
        "axial_strain_at_peak": peak.axial_strain,
        "volumetric_strain_at_peak": peak.volumetric_strain,
    }  # fmt: skip


def _event_statistics(events) -> dict:
    """Number of events and families, b-value (:func:`labquake.stats.catalogue_b_value`:
    NaN below 10 events), magnitude range."""
    import numpy as np

    from labquake.stats import catalogue_b_value

    mags = np.asarray(events["magnitude"], float) if len(events) else np.zeros(0)
    roles = np.asarray(events["role"]) if "role" in events else np.zeros(0)
    fit = catalogue_b_value(mags)
    return {
        "n_events": len(events), "n_families": int(np.sum(roles == "mainshock")),
        "b_value": fit.b, "b_std": fit.std, "mc": fit.mc,
        "magnitude_min": float(np.nanmin(mags)) if mags.size else math.nan,
        "magnitude_max": float(np.nanmax(mags)) if mags.size else math.nan,
    }  # fmt: skip


def _catalogue(run_file: Path, events_file: Path, threshold_factor, threshold):
    """The run's catalogue: read back when it is newer than the run file, was made by the
    same rule and has every column the catalogue step writes now (one of an earlier
    labquake lacks some: made again), else made by the one catalogue step of ``labquake run``
    (:func:`labquake.catalog.catalogue_run`, with ``threshold_factor`` x the loading
    velocity as its floor, or ``threshold``) and written."""
    from dataclasses import asdict, replace

    from labquake.catalog import DETECTION_DEFAULTS, catalogue_run
    from labquake.data_schema import EXTRA_EVENT_COLUMNS, read_catalog, write_catalog

    defaults = replace(DETECTION_DEFAULTS, loading_factor=float(threshold_factor))
    if events_file.exists() and events_file.stat().st_mtime >= run_file.stat().st_mtime:
        events = read_catalog(events_file)
        same_rule = (events.attrs.get("detection_defaults") == str(asdict(defaults))
                     and all(c.name in events.columns for c in EXTRA_EVENT_COLUMNS))  # fmt: skip
        given = events.attrs.get("detection_rule") == "given"
        if same_rule and (
            (threshold is None and not given)
            or (threshold is not None and given and events.attrs.get("threshold") == threshold)
        ):
            return events, float(events.attrs["threshold"])
    events = catalogue_run(run_file, threshold=threshold, defaults=defaults)
    write_catalog(events, events_file)
    return events, float(events.attrs["threshold"])


@contextlib.contextmanager
def _report_compiling(topic: str | None, run_id: str):
    """While open, in a Dask worker: the first kernel numba compiles (a cold cache) is
    reported to the sweep's client as an event of ``topic`` (``Worker.log_event``), which
    says it once for all its workers (:func:`_compile_notice`); the worker prints nothing.
    Nothing outside a worker or without a ``topic``."""
    worker = None
    if topic is not None:
        try:
            from distributed import get_worker

            worker = get_worker()
        except (ImportError, ValueError):  # (not in a worker: no one to tell)
            worker = None
    if worker is None:
        yield
        return
    from labquake.solver.drivers._progress import on_first_compile

    def tell():
        with contextlib.suppress(Exception):  # (the run goes on, told or not)
            worker.log_event(topic, {"run_id": run_id, "worker": worker.address})

    with on_first_compile(tell):
        yield


@contextlib.contextmanager
def _compile_notice(client, topic: str, enabled: bool):
    """While open, the client says in one line on stderr, once, that the workers' numba
    compiles labquake's kernels, when the first worker reports it (:func:`_report_compiling`);
    ``enabled=False`` (``-q``): nothing."""
    if not enabled:
        yield
        return
    said = threading.Lock()

    def handler(event):
        if said.acquire(blocking=False):
            print("labquake sweep: numba is compiling labquake's kernels in the workers "
                  "(they are not in its cache: the first run after an install or a change of "
                  "them); this takes a few minutes, once", file=sys.stderr, flush=True)  # fmt: skip

    client.subscribe_topic(topic, handler)
    try:
        yield
    finally:
        with contextlib.suppress(Exception):  # (a client that lost its scheduler)
            client.unsubscribe_topic(topic)


def run_task(run_dir: str, run_id: str, config: str, threshold_factor=DEFAULT_THRESHOLD_FACTOR,
             threshold=None, compile_topic: str | None = None) -> dict:  # fmt: skip
    """One run of a sweep, on a worker: simulate it (or resume it from its checkpoint, or
    skip it when its run file is complete), then detect, cluster and measure its events.

    Never raises for a failed run: returns ``status="failed"`` and the ``error``.  Appends
    what it did to ``run_dir/sweep.json`` (actions, wall times).  Prints nothing: with
    ``compile_topic``, the first kernel numba compiles is reported to the client as an
    event of that topic, which the client says once for all its workers.
    """
    with _one_numba_thread(), _report_compiling(compile_topic, run_id):
        return _run_task(Path(run_dir), run_id, config, threshold_factor, threshold)


@contextlib.contextmanager
def _one_numba_thread():
    """A worker's run on one numba thread (the workers share the cores), for the calling
    thread and the run only, its count given back after.  Not through
    ``NUMBA_NUM_THREADS``: set in a process where numba runs (a client of threads in a
    notebook), numba's next compilation raises once its threads run with another count,
    and set before numba loads it binds the whole process for good.  (The workers of
    :func:`sweep`'s own cluster start with it set to 1.)"""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(1)
    try:
        yield
    finally:
        numba.set_num_threads(before)


def _run_task(folder: Path, run_id: str, config: str, threshold_factor, threshold) -> dict:
    t0 = time.perf_counter()
    run_file = folder / "run.nc"
    result = {"run_id": run_id, "status": "failed", "error": "", "action": ""}
    try:
        from labquake.solver import resume, simulate
        from labquake.solver.drivers.fault import checkpoint_path
        from labquake.solver.output.checkpoint import CheckpointMismatch
        from labquake.solver.output.writer import RunFileDamaged
        from labquake.solver.scenes import scene_from_toml

        folder.mkdir(parents=True, exist_ok=True)
        attrs = _read_attrs(run_file) if run_file.exists() else None
        status = "" if attrs is None else str(attrs.get("status", ""))
        if status == "complete":
            result["action"] = "skipped"
        elif attrs is not None and checkpoint_path(run_file).exists():
            result["action"] = "resumed"
            try:
                resume(run_file, progress=False)
            # killed mid-write (rows before the checkpoint lost), or between a new run's
            # first flush and its deleting the replaced run's checkpoint
            except (RunFileDamaged, CheckpointMismatch) as exc:
                logger.warning("run %s cannot be resumed (%s): simulated again from t = 0",
                               run_id, exc)  # fmt: skip
                result["action"] = "restarted"
                scene = scene_from_toml(config, where=f"run {run_id!r}")
                simulate(scene, run_file, progress=False, overwrite=True)
        else:
            # new, or stopped before its first checkpoint (or an unreadable file): from t = 0
            result["action"] = "simulated" if not run_file.exists() else "restarted"
            scene = scene_from_toml(config, where=f"run {run_id!r}")
            simulate(scene, run_file, progress=False, overwrite=True)  # its own file
        if _is_triaxial(scene_from_toml(config, where=f"run {run_id!r}")):
            result.update(_triaxial_statistics(run_file))
        else:
            events, thr = _catalogue(run_file, folder / "events.csv", threshold_factor,
                                     threshold)  # fmt: skip
            result.update(_run_statistics(run_file, events), threshold=thr)
        result["status"] = "complete"
    except Exception as exc:  # reported in summary.csv; the next sweep resumes the run
        result["error"] = f"{type(exc).__name__}: {exc}"
    result["wall_time"] = time.perf_counter() - t0
    result["wall_time_total"] = _log_call(folder, run_id, result)
    return result


def _log_call(folder: Path, run_id: str, result: dict) -> float:
    """Append this call to ``sweep.json``; returns the wall time summed over the calls that
    simulated the run (skipped calls, which only read it back, are left out)."""
    log = folder / "sweep.json"
    calls = []
    try:
        calls = json.loads(log.read_text())["calls"]
    except (OSError, ValueError, KeyError, TypeError):
        pass
    calls.append({k: result.get(k) for k in ("action", "status", "error", "wall_time")})
    calls[-1]["finished"] = time.strftime("%Y-%m-%dT%H:%M:%S%z")
    total = sum(float(c.get("wall_time") or 0.0) for c in calls if c.get("action") != "skipped")
    try:
        folder.mkdir(parents=True, exist_ok=True)
        partial = partial_path(log)
        partial.write_text(json.dumps({"run_id": run_id, "wall_time_total": total,
                                       "calls": calls}, indent=1))  # fmt: skip
        os.replace(partial, log)
    except OSError:
        pass
    return total


# -- the sweep ---------------------------------------------------------------------------------
@dataclass
class SweepResult:
    """What :func:`sweep` wrote and found."""

    out_dir: Path
    summary: object  # pandas.DataFrame, one row per run (summary.csv)
    catalogue: object  # pandas.DataFrame, all runs (catalog.csv); None: triaxial runs
    statistics: object  # pandas.DataFrame (statistics.csv)
    seconds: float
    n_workers: int

    @property
    def failed(self) -> list:
        s = self.summary
        return list(s.loc[s["status"] != "complete", "run_id"])


def _cores() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:
        return max(1, os.cpu_count() or 1)


def _local_cluster(n_workers: int, allowed_failures: int):
    import logging

    import dask
    from distributed import LocalCluster

    with dask.config.set({"distributed.scheduler.allowed-failures": int(allowed_failures)}):
        return LocalCluster(
            n_workers=n_workers, threads_per_worker=1, processes=True,
            env={"NUMBA_NUM_THREADS": "1"}, dashboard_address=None,
            silence_logs=logging.ERROR,
        )  # fmt: skip


def _check_scheduler(scheduler) -> None:
    """``scheduler`` is None, an address or a running ``distributed.Client`` (else
    ``TypeError``, or ``ValueError`` for an empty address or a closed client)."""
    if scheduler is None:
        return
    if isinstance(scheduler, str):
        if not scheduler.strip():
            raise ValueError(f"scheduler is {scheduler!r}; expected the address of a running "
                             "Dask scheduler, e.g. 'tcp://host:8786'")  # fmt: skip
        return
    from distributed import Client

    if not isinstance(scheduler, Client):
        hint = ""
        if hasattr(scheduler, "scheduler_address"):  # a cluster object (LocalCluster...)
            hint = "; for a cluster, pass cluster.scheduler_address or Client(cluster)"
        raise TypeError(f"scheduler is {scheduler!r} ({type(scheduler).__name__}); expected "
                        "the address of a running Dask scheduler (a str, e.g. "
                        f"'tcp://host:8786') or a distributed.Client{hint}")  # fmt: skip
    if scheduler.status in ("closing", "closed"):
        raise ValueError(f"scheduler is a distributed.Client whose status is "
                         f"{scheduler.status!r}; expected one that is running")  # fmt: skip


def _connect(scheduler: str):
    from distributed import Client

    try:
        return Client(scheduler, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise ValueError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from None


def sweep(campaign, out_dir, scheduler=None, n_workers: int | None = None,
          allowed_failures: int = 0, progress: bool = True,
          report: bool = True, overwrite: bool = False) -> SweepResult:  # fmt: skip
    """Run a campaign on Dask distributed and catalogue it.

    Parameters
    ----------
    campaign : path or Campaign
        Campaign file (:func:`load_campaign`).
    out_dir : path
        Output folder: ``runs/<run_id>/run.nc`` (+ checkpoint, ``events.csv``,
        ``sweep.json``), ``catalog.csv``, ``catalog.xml``, ``summary.csv``,
        ``statistics.csv``, ``campaign.toml`` (a copy of the campaign) and ``report/``
        (see ``report``).
    scheduler : str or distributed.Client, optional
        A running Dask scheduler: its address (``tcp://host:8786``), to which the sweep
        connects a client of its own and closes it at the end, or a ``distributed.Client``
        you hold, which the sweep uses and leaves open.  Its workers must import labquake
        and see ``out_dir`` at the same path.  Default: an embedded ``LocalCluster`` of
        ``n_workers`` processes with one thread each.
    n_workers : int, optional
        Workers of the embedded cluster (default: the cores, at most one per run to do).
    allowed_failures : int
        Embedded cluster: how many times a run's worker may die before the run is reported
        failed in this call (``distributed.scheduler.allowed-failures``); a run given to a
        new worker resumes from its checkpoint.  0 (default): reported at once, resumed by
        the next call.  With ``scheduler``, that scheduler's own setting applies.
    progress : bool
        A line on stderr with the campaign's projected wall time first, one when the
        workers' numba compiles labquake's kernels (a cold cache: said once, however many
        workers compile), and one per finished run.
    report : bool
        Write what ``labquake report`` writes for the complete runs and their catalogues
        into ``out_dir/report`` (``labquake.report.report``: ``report.csv`` and
        ``report.md``, one column per run named by its run id, and the figures; with
        several runs each run's in ``report/<run_id>/`` and the trends against σ3 in
        ``trends.png``), again at every call.  True (default); False skips it
        (``labquake sweep --no-report``).  A report that fails does not fail the sweep:
        its error goes to ``report/error.txt`` and to stderr, and the results stand.  A
        campaign of triaxial runs gets the triaxial report (``labquake.report_triaxial``:
        each run's strength, modulus, dilatancy and damage beside the paper's Section II,
        its curves and damage maps, the runs' curves side by side in
        ``calibration.png`` and the Mohr–Coulomb envelope of their peaks in
        ``envelope.png``); it has no catalogue.
    overwrite : bool
        A folder that holds another campaign (its ``campaign.toml`` says something else:
        another grid, other overrides) is refused, naming what differs, unless True
        (``labquake sweep --overwrite``): then it becomes this campaign's folder (its
        ``campaign.toml``, summary, catalogue, statistics and report are this campaign's;
        the runs of both stay under ``runs/``, and those of the same run id are this
        campaign's runs, as the scene check says).  The same campaign again resumes it.

    Returns
    -------
    SweepResult

    Raises
    ------
    TypeError
        ``scheduler`` is neither an address nor a ``distributed.Client``.
    ValueError
        A bad campaign (:func:`load_campaign`, :func:`resolve_scenes`) or option, an output
        folder that cannot be made, a scheduler that cannot be reached: before any run
        starts or anything is written.
    """
    t_start = time.perf_counter()
    if not isinstance(campaign, Campaign):
        campaign = load_campaign(campaign)
    if (
        isinstance(allowed_failures, bool)
        or not isinstance(allowed_failures, int)
        or (allowed_failures < 0)
    ):
        raise ValueError(f"allowed_failures is {allowed_failures!r}; expected an integer >= 0")
    if n_workers is not None and (isinstance(n_workers, bool) or not isinstance(n_workers, int)
                                  or n_workers < 1):  # fmt: skip
        raise ValueError(f"n_workers is {n_workers!r}; expected an integer >= 1")
    _check_scheduler(scheduler)
    if scheduler is not None and n_workers is not None:
        raise ValueError("n_workers sets the embedded cluster; with a scheduler the cluster "
                         "has its own workers")  # fmt: skip
    from labquake.solver.scenes import scene_to_toml

    scenes = resolve_scenes(campaign)  # every run checked before any work
    configs = {rid: scene_to_toml(s) for rid, s in scenes.items()}
    triaxial = all(_is_triaxial(s) for s in scenes.values())
    out = Path(out_dir).resolve()
    if out.exists() and not out.is_dir():
        raise ValueError(f"output folder {str(out)!r} is a file; expected a folder (or a new name)")
    for run in campaign.runs:  # (first: a run made from another scene is named)
        _check_existing(out / "runs" / run.run_id, configs[run.run_id], run.run_id)
    replaced = _check_campaign(out, campaign, overwrite)
    todo = [r for r in campaign.runs
            if (_read_attrs(out / "runs" / r.run_id / "run.nc") or {}).get("status")
            != "complete"]  # fmt: skip
    # the cluster is started (or reached) before anything is written
    client, cluster, owned = _open_client(scheduler, n_workers, allowed_failures, len(todo))
    try:
        try:
            (out / "runs").mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ValueError(f"cannot create the output folder {str(out)!r}: {exc}") from None
        with _folder_lock(out):
            if progress and todo:  # what the campaign will take, before its first step
                workers = max(1, sum(client.nthreads().values()))
                print(_projection_line(scenes, todo, len(campaign.runs), workers),
                      file=sys.stderr, flush=True)  # fmt: skip
            if replaced:  # (the other campaign's files describe other runs)
                _clear_report(out)
                for name in ("catalog.csv", "catalog.xml", "statistics.csv"):
                    (out / name).unlink(missing_ok=True)
            (out / "campaign.toml").write_text(campaign.text, encoding="utf-8")
            results: dict = {}
            try:
                n = _run_all(client, campaign, out, configs, results, progress)
            except BaseException:
                _summary(campaign, out, results, triaxial)  # what finished, the rest "pending"
                raise
            finally:
                _close(client, cluster, owned)
            summary = _summary(campaign, out, results, triaxial)
            if triaxial:  # (no events: the statistics are the peaks' envelope)
                catalogue, statistics = None, _strength_statistics(campaign, out, summary)
            else:
                catalogue, statistics = _combine(campaign, out, summary)
            if report:
                _report(out, summary, triaxial)
            elif any(r.get("action") != "skipped" for r in results.values()):
                _clear_report(out)  # (runs done now: an earlier report describes others)
    finally:
        _close(client, cluster, owned)
    return SweepResult(out, summary, catalogue, statistics, time.perf_counter() - t_start, n)


def _projection_line(scenes: dict, todo: list, n_runs: int, workers: int) -> str:
    """The line a sweep starts with: the steps of the runs to do (``t_end / time_step``
    each, from t = 0: a run resumed has fewer) and their projected wall time on
    ``workers`` (one thread each), from the recorded cost per grain and step
    (:mod:`labquake.solver.drivers._progress`)."""
    from labquake.solver.drivers._progress import (
        COST_BASIS,
        COST_PER_GRAIN_STEP,
        estimated_grains,
        format_duration,
        long_run,
    )
    from labquake.solver.drivers._runner import latest_end

    steps, grains, costs = 0.0, 0.0, []
    for run in todo:
        s = scenes[run.run_id]
        end = latest_end(s)[0]  # (a triaxial scene without t_end: to its axial strain)
        n, g = end / s.time_step, estimated_grains(s)
        steps, grains = steps + n, grains + g
        costs.append(n * g * COST_PER_GRAIN_STEP)
    seconds = max(sum(costs) / workers, max(costs))
    return (f"labquake sweep: {len(todo)} of {n_runs} runs to do, {steps:,.0f} steps in all "
            f"(t_end / time_step, about {grains / len(todo):,.0f} grains each): about "
            f"{format_duration(seconds)} of wall time on {workers} worker"
            f"{'s' if workers != 1 else ''} ({COST_BASIS})"
            + long_run(seconds, "the campaign's t_end"))  # fmt: skip


def _open_client(scheduler, n_workers, allowed_failures, n_todo):
    """``(client, cluster, owned)``: the caller's client as given (``owned`` False: it is
    left open), or a client of the sweep's own to an address or to an embedded cluster."""
    from distributed import Client

    if isinstance(scheduler, Client):
        return scheduler, None, False
    if scheduler is not None:
        return _connect(scheduler), None, True
    n = n_workers or max(1, min(_cores(), n_todo or 1))
    cluster = _local_cluster(n, allowed_failures)
    try:
        return Client(cluster), cluster, True
    except BaseException:
        cluster.close()
        raise


def _close(client, cluster, owned: bool = True) -> None:
    if owned:
        client.close()
    if cluster is not None:
        cluster.close()


def _folder_lock(out: Path):
    """One sweep at a time in a folder: an exclusive ``flock`` on ``DIR/.sweep.lock``."""
    from labquake._folders import folder_lock

    return folder_lock(out, "labquake sweep", name=".sweep.lock")


def _run_all(client, campaign, out, configs, results, progress) -> int:
    """Every run through Dask; fills ``results[run_id]``; returns the number of workers."""
    from distributed import as_completed

    active = {}
    notice = contextlib.ExitStack()
    try:
        n = len(client.nthreads())
        pending = list(campaign.runs)
        queue = as_completed()
        call = uuid.uuid4().hex[:8]
        topic = f"labquake-sweep-{call}-compiling"

        def top_up():
            # as many runs in flight as worker threads: each worker holds one run at a time,
            # so a worker that dies takes only its own run with it
            cap = max(1, sum(client.nthreads().values()))
            while pending and len(active) < cap:
                run = pending.pop(0)
                fut = client.submit(
                    run_task, str(out / "runs" / run.run_id), run.run_id, configs[run.run_id],
                    campaign.threshold_factor, campaign.threshold, topic,
                    key=f"labquake-sweep-{call}-{run.run_id}", pure=False,
                )  # fmt: skip
                active[fut] = (run, time.perf_counter())
                queue.add(fut)

        notice.enter_context(_compile_notice(client, topic, progress))
        top_up()
        for fut in queue:
            run, submitted = active.pop(fut)
            try:
                res = fut.result()
            except Exception as exc:  # the worker died (KilledWorker), or the task was lost
                res = {"run_id": run.run_id, "status": "failed", "action": "killed",
                       "error": f"{type(exc).__name__}: {exc}",
                       "wall_time": time.perf_counter() - submitted}  # fmt: skip
                folder = out / "runs" / run.run_id
                res["wall_time_total"] = _log_call(folder, run.run_id, res)
            results[run.run_id] = res
            if progress:
                print(_progress_line(len(results), len(campaign.runs), res), file=sys.stderr,
                      flush=True)  # fmt: skip
            top_up()
    finally:
        for fut in active:
            fut.cancel()
        notice.close()
    return n


def _progress_line(k: int, n: int, res: dict) -> str:
    head = f"[{k}/{n}] {res['run_id']}: "
    if res["status"] != "complete":
        return head + f"failed ({res.get('action') or 'run'}): {res.get('error', '')}"
    if "peak_differential_stress" in res:  # (a triaxial run)
        return head + (f"complete ({res['action']}, {res.get('wall_time', math.nan):.1f} s), "
                       f"peak sigma1 - sigma3 {res['peak_differential_stress'] / 1e6:.1f} MPa")
    return head + (f"complete ({res['action']}, {res.get('wall_time', math.nan):.1f} s), "
                   f"{res['n_events']} events")  # fmt: skip


def _summary(campaign: Campaign, out: Path, results: dict, triaxial: bool = False):
    import pandas as pd

    columns = TRIAXIAL_COLUMNS if triaxial else SUMMARY_COLUMNS
    keys = []
    for run in campaign.runs:
        keys += [k for k in run.overrides if k not in keys]
    rows = []
    for run in campaign.runs:
        res = results.get(run.run_id, {"status": "pending", "error": "not finished (the sweep "
                                       "was interrupted)", "action": ""})  # fmt: skip
        row = {"run_id": run.run_id, "scene": run.scene}
        for k in keys:
            row[k if k not in columns else f"scene.{k}"] = run.overrides.get(k)
        for k in columns:
            row[k] = res.get(k, math.nan)
        row["run_file"] = str(Path("runs") / run.run_id / "run.nc")
        rows.append(row)
    summary = pd.DataFrame(rows)
    for k in keys:  # (a key some runs do not give: integers stay integers, not floats)
        given = [v for run in campaign.runs if (v := run.overrides.get(k)) is not None]
        if len(given) == len(campaign.runs) or not given:
            continue
        column = k if k not in columns else f"scene.{k}"
        if all(isinstance(v, bool) for v in given):
            summary[column] = pd.array([run.overrides.get(k) for run in campaign.runs],
                                       dtype="boolean")  # fmt: skip
        elif all(isinstance(v, int) and not isinstance(v, bool) for v in given):
            summary[column] = pd.array([run.overrides.get(k) for run in campaign.runs],
                                       dtype="Int64")  # fmt: skip
    summary.to_csv(out / "summary.csv", index=False, lineterminator="\n")
    return summary


def _clear_report(out: Path) -> None:
    """Remove the report an earlier sweep left in ``DIR/report`` (its tables, figures and
    error note), so that the folder never shows a report of other runs than its summary's
    (a campaign replaced with ``--overwrite``, a report that failed)."""
    from labquake.report import earlier_report

    target = out / "report"
    for p in [*earlier_report(target), target / "error.txt"]:
        p.unlink(missing_ok=True)
    for sub in sorted((p for p in target.glob("*") if p.is_dir()), reverse=True):
        with contextlib.suppress(OSError):
            sub.rmdir()  # (a run's figure folder, emptied above)


def _report(out: Path, summary, triaxial: bool = False) -> None:
    """``labquake report`` across the complete runs, into ``DIR/report`` (the paper-vs-run
    table with one column per run, its figures; the trends against σ3, or for triaxial
    runs their curves side by side and the envelope of their peaks).  A report that fails
    does not cost the sweep its results: the error goes to ``DIR/report/error.txt`` and to
    stderr."""
    import sys

    from labquake.report import report

    done = list(summary.loc[summary["status"] == "complete", "run_id"])
    target = out / "report"
    if not done:
        _clear_report(out)
        target.mkdir(parents=True, exist_ok=True)
        (target / "error.txt").write_text("no run of the campaign is complete: no report "
                                          "(summary.csv gives each run's status)\n")  # fmt: skip
        return
    runs = [out / "runs" / r / "run.nc" for r in done]
    events = [None if triaxial else out / "runs" / r / "events.csv" for r in done]
    try:
        report(runs if len(runs) > 1 else runs[0], target,
               events=events if len(runs) > 1 else events[0], labels=done)  # fmt: skip
        (target / "error.txt").unlink(missing_ok=True)  # (an earlier sweep's failure)
    except Exception as exc:
        _clear_report(out)  # (an earlier sweep's would describe other runs)
        target.mkdir(parents=True, exist_ok=True)
        (target / "error.txt").write_text(f"{type(exc).__name__}: {exc}\n")
        print(f"labquake sweep: the report across runs failed: {exc}", file=sys.stderr)


def _combine(campaign: Campaign, out: Path, summary):
    """The combined catalogue of the complete runs, and its statistics per grid value."""
    import numpy as np
    import pandas as pd

    from labquake.catalog import write_quakeml
    from labquake.data_schema import read_catalog, write_catalog

    parts, units = [], {}
    complete = list(summary.loc[summary["status"] == "complete", "run_id"])
    for k, run_id in enumerate(complete):
        ev = read_catalog(out / "runs" / run_id / "events.csv")
        units.update(ev.attrs.get("units", {}))
        ev = ev.assign(run_id=pd.array([run_id] * len(ev), dtype=object),
                       run_event_id=ev["event_id"].astype(np.int64), _run=k)  # fmt: skip
        parts.append(ev)
    if parts:
        # a run without events adds no rows, and its empty columns would turn the text
        # columns of the others into object (pandas >= 3 reads them back as str)
        cat = pd.concat([p for p in parts if len(p)] or parts, ignore_index=True)
    else:
        from labquake.data_schema import empty_catalog

        none = np.zeros(0, np.int64)
        text = pd.Series([], dtype=object)
        cat = empty_catalog().assign(family_id=none, role=text, parent_id=none, run_id=text,
                                     run_event_id=none, _run=none)  # fmt: skip
    # one catalogue in the contract's order (t_start, runs in campaign order for ties),
    # event_id 0..N-1; families and parents renumbered so they stay unique across runs
    cat = cat.sort_values(["t_start", "_run"], kind="mergesort").reset_index(drop=True)
    new_id = {(r, e): i for i, (r, e) in enumerate(zip(cat["_run"], cat["run_event_id"],
                                                      strict=True))}  # fmt: skip
    cat["event_id"] = np.arange(len(cat), dtype=np.int64)
    for name in ("parent_id", "nearest_id"):  # (both name an event of the same run)
        if name in cat:
            ids = cat[name].fillna(-1).astype(np.int64)  # (a run of one event has none)
            pairs = zip(cat["_run"], ids, strict=True)
            cat[name] = np.array([new_id.get((r, p), -1) if p >= 0 else -1 for r, p in pairs],
                                 dtype=np.int64)  # fmt: skip
    if "family_id" in cat:
        fam = pd.Series(list(zip(cat["_run"], cat["family_id"], strict=True)), dtype=object)
        order = {f: i for i, f in enumerate(sorted(set(fam)))}
        cat["family_id"] = np.array([order[f] for f in fam], dtype=np.int64)
    cols = ["event_id", "run_id", "run_event_id"]
    cat = cat[cols + [c for c in cat.columns if c not in cols and c != "_run"]]
    units.update({"run_id": "", "run_event_id": "1"})
    cat.attrs = {
        "units": {k: v for k, v in units.items() if k in cat.columns},
        "source": "labquake sweep", "scene": campaign.name, "campaign": campaign.name,
        "runs": complete,
        "threshold_factor": campaign.threshold_factor if campaign.threshold is None else None,
        "threshold": campaign.threshold,
    }  # fmt: skip
    write_catalog(cat, out / "catalog.csv")
    write_quakeml(cat, out / "catalog.xml")
    statistics = _statistics(campaign, cat, summary)
    statistics.to_csv(out / "statistics.csv", index=False, lineterminator="\n")
    return cat, statistics


def _groups(campaign: Campaign, summary) -> list:
    """``(key, value, run_ids)``: the complete runs pooled (``"all"``), then those of each
    value of each varying key."""
    done = summary[summary["status"] == "complete"]
    groups = [("all", "", list(done["run_id"]))]
    keys = []
    for run in campaign.runs:
        keys += [k for k in run.varying if k not in keys]
    for key in keys:
        values = []
        for run in campaign.runs:
            v = run.varying.get(key)
            if v is not None and v not in values:
                values.append(v)
        for v in values:
            ids = [r.run_id for r in campaign.runs
                   if r.varying.get(key) == v and r.run_id in set(done["run_id"])]  # fmt: skip
            groups.append((key, _format_value(v), ids))
    return groups


def _statistics(campaign: Campaign, cat, summary):
    """Rows: all runs pooled, then each value of each varying key (its runs pooled)."""
    import pandas as pd

    rows = []
    for key, value, ids in _groups(campaign, summary):
        sel = cat[cat["run_id"].isin(ids)]
        rows.append({"key": key, "value": value, "n_runs": len(ids), **_event_statistics(sel)})
    return pd.DataFrame(rows)


def _strength_statistics(campaign: Campaign, out: Path, summary):
    """A triaxial campaign's ``statistics.csv``: for all complete runs pooled, then for
    each value of each varying key, the runs' peak differential stress (mean, standard
    deviation) and the Mohr–Coulomb envelope of the peaks they reached
    (:func:`labquake.stats.mohr_coulomb_fit`, ``n_peaks`` of them; NaN where they are at
    fewer than two confinements, or their strength does not grow with it)."""
    import numpy as np
    import pandas as pd

    from labquake.stats import mohr_coulomb_fit

    peaks = summary.set_index("run_id")
    rows = []
    for key, value, ids in _groups(campaign, summary):
        q = peaks.loc[ids, "peak_differential_stress"].to_numpy(float)
        reached = peaks.loc[ids, "peak_reached"].astype("boolean").fillna(False).to_numpy(bool)
        s1 = peaks.loc[ids, "peak_sigma1"].to_numpy(float)[reached]
        s3 = peaks.loc[ids, "peak_sigma3"].to_numpy(float)[reached]
        q = q[np.isfinite(q)]
        row = {"key": key, "value": value, "n_runs": len(ids), "n_peaks": int(reached.sum()),
               "peak_differential_stress_mean": float(np.mean(q)) if q.size else math.nan,
               "peak_differential_stress_std": float(np.std(q, ddof=1)) if q.size > 1
               else math.nan}  # fmt: skip
        envelope = dict.fromkeys(("friction_angle_deg", "cohesion", "ucs"), math.nan)
        try:
            fit = mohr_coulomb_fit(s3, s1)
            envelope = {"friction_angle_deg": fit.friction_angle_deg,
                        "cohesion": fit.cohesion, "ucs": fit.ucs}  # fmt: skip
        except ValueError:  # (one confinement, or none complete)
            pass
        rows.append({**row, **envelope})
    statistics = pd.DataFrame(rows)
    statistics.to_csv(out / "statistics.csv", index=False, lineterminator="\n")
    return statistics


# -- command line ------------------------------------------------------------------------------
def format_summary(result: SweepResult) -> str:
    """A plain-text table of the runs of a sweep."""
    import pandas as pd

    def text(value, form):
        return "" if pd.isna(value) else format(value, form)

    s = result.summary
    triaxial = result.catalogue is None  # (a campaign of triaxial runs: their peaks)
    width = max([40, *(len(r) for r in s["run_id"])])
    heads = ("q_peak[MPa]", "eps1[%]") if triaxial else ("events", "b")
    lines = [f"{'run_id':<{width}s} {'status':<9s} {'action':<10s} {'wall[s]':>8s} "
             f"{heads[0]:>11s} {heads[1]:>7s}"]  # fmt: skip
    for r in s.itertuples():
        action = r.action if isinstance(r.action, str) else ""
        wall = text(r.wall_time, ".1f")
        if triaxial:  # (">": a peak not reached, a lower bound of the strength)
            a = text(r.peak_differential_stress / 1e6, ".1f")
            a = f">{a}" if a and r.peak_reached is False else a
            b = text(100 * r.axial_strain_at_peak, ".3f")
        else:
            a = "" if pd.isna(r.n_events) else str(int(r.n_events))
            b = text(r.b_value, ".2f")
        lines.append(f"{r.run_id:<{width}s} {r.status:<9s} {action:<10s} {wall:>8s} {a:>11s} "
                     f"{b:>7s}")  # fmt: skip
        if r.status != "complete" and isinstance(r.error, str) and r.error:
            lines.append(f"    {r.error}")
    out = result.out_dir
    found = "" if triaxial else f"{len(result.catalogue)} events, "
    lines += ["", f"{len(s) - len(result.failed)} of {len(s)} runs complete, {found}"
              f"{result.seconds:.1f} s on {result.n_workers} worker"
              f"{'s' if result.n_workers != 1 else ''}"]  # fmt: skip
    if triaxial:
        lines.append(f"summary {out / 'summary.csv'}, statistics (peaks, Mohr-Coulomb "
                     f"envelope) {out / 'statistics.csv'}")  # fmt: skip
    else:
        lines.append(f"summary {out / 'summary.csv'}, catalogue {out / 'catalog.csv'} "
                     f"(QuakeML {out / 'catalog.xml'}), statistics {out / 'statistics.csv'}")
    if result.failed:
        lines.append("run the same command again to resume the runs that did not complete")
    return "\n".join(lines)


def _cmd_sweep(args) -> int:
    if args.scheduler is not None and args.allowed_failures is not None:
        raise ValueError("--allowed-failures sets the embedded cluster; a running scheduler "
                         "has its own (distributed.scheduler.allowed-failures)")  # fmt: skip
    try:
        result = sweep(args.campaign, args.out, scheduler=args.scheduler,
                       n_workers=args.workers, allowed_failures=args.allowed_failures or 0,
                       progress=not args.quiet, report=not args.no_report,
                       overwrite=args.overwrite)  # fmt: skip
    except KeyboardInterrupt:
        print(f"labquake sweep: interrupted; {Path(args.out) / 'summary.csv'} lists the runs "
              "not finished, which the same command resumes", file=sys.stderr)  # fmt: skip
        return 130
    print(format_summary(result))
    return 1 if result.failed else 0


def add_sweep_parser(subparsers) -> argparse.ArgumentParser:
    """Add the ``sweep`` subcommand to an argparse subparsers object."""
    p = subparsers.add_parser(
        "sweep",
        help="run a campaign of runs on Dask and catalogue them",
        description="Simulate every run of a campaign file (a scene, overrides and a grid "
        "whose product gives the runs) on Dask distributed, each in DIR/runs/<run_id>/, then "
        "detect, cluster and measure their events and write DIR/catalog.csv, "
        "DIR/catalog.xml, DIR/summary.csv and DIR/statistics.csv (a campaign of triaxial "
        "runs: each run's peak strength in DIR/summary.csv, their Mohr-Coulomb envelope in "
        "DIR/statistics.csv). Complete runs are skipped; runs that failed or were killed are "
        "resumed from their checkpoints by the next call.",
        epilog="Exit status 0 when every run is complete, 1 when some failed (run the command "
        "again to resume them), 2 on a bad campaign. docs/sweep.md has the file format.",
    )
    p.add_argument("campaign", help="campaign TOML file")
    add_out_option(p, "out", required=True, metavar="DIR", help="output folder")
    p.add_argument("--scheduler", metavar="ADDRESS", default=None,
                   help="a running Dask scheduler (tcp://host:8786) instead of the embedded "
                   "LocalCluster")  # fmt: skip
    p.add_argument("--workers", type=int, default=None,
                   help="workers of the embedded cluster (default: the cores, at most one "
                   "per run to do)")  # fmt: skip
    p.add_argument("--allowed-failures", type=int, default=None, metavar="N",
                   help="embedded cluster: worker deaths a run survives within this call "
                   "(resuming from its checkpoint) before it is reported failed [0]")  # fmt: skip
    p.add_argument("-q", "--quiet", action="store_true", help="no line per finished run")
    p.add_argument("--no-report", action="store_true",
                   help="skip the report across runs (DIR/report: labquake report; a "
                   "triaxial campaign has none)")  # fmt: skip
    p.add_argument("--overwrite", action="store_true",
                   help="make a folder that holds another campaign this one's (refused "
                   "without)")  # fmt: skip
    p.set_defaults(func=_cmd_sweep)
    return p
