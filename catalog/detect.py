"""Space–time detection and measurement of slip events on a fault.

An event is a connected region of the (time, x) plane where the slip rate exceeds a
threshold, grown with hysteresis: it starts where ``slip_rate > threshold`` and grows through
samples with ``slip_rate > threshold_off`` (definitions: ``docs/physics.md``, "Events").
Connected regions are labelled with :func:`scipy.ndimage.label` (8-connectivity by default);
an optional merge tolerance bridges gaps of up to ``merge_samples`` samples and
``merge_stations`` stations between regions.

Measurements (one row per event, contract v1 columns):

.. math::

    M_0 = G\\,W \\int \\delta(x)\\,dx, \\qquad M_w = \\tfrac{2}{3}(\\log_{10} M_0 - 9.1)

    \\Delta\\sigma_A = \\langle \\tau_0 - \\tau_1 \\rangle_x, \\qquad
    \\Delta\\sigma_E = \\frac{\\int (\\tau_0 - \\tau_1)\\,\\delta\\,dx}{\\int \\delta\\,dx}

    E_D = W\\iint \\tau V\\,dt\\,dx, \\quad
    E_R = W\\iint \\left[\\tfrac{\\tau_0+\\tau_1}{2} - \\tau\\right] V\\,dt\\,dx, \\quad
    E_G = W\\iint (\\tau - \\tau_{min}) V\\,dt\\,dx, \\quad
    E_H = W\\int \\tau_{min}\\,\\delta\\,dx

where the event slip at a station is :math:`\\delta = \\int V\\,dt` over the event's span at
that station, :math:`\\tau_0`, :math:`\\tau_1` are the shear stresses on the samples just
before and just after that span, and :math:`\\tau_{min}` the minimum during it.  Integrals use
tributary weights (half-way to each neighbour, clipped at the ends) in time and along the
fault, so non-uniform sampling and station spacing are exact for piecewise-constant fields.

Missing samples (NaN): runs of at most ``max_gap`` samples at a station are filled by
linear interpolation in time (the event is flagged ``gap``); longer runs are treated as
"no data": they never seed or grow an event, and an event that touches one is flagged
``gap`` and ``truncated``; the catalogue's ``attrs["missing_samples"]`` counts their
station-samples (an event wholly inside them is not in the catalogue).

Chunked mode (``block_rows``) reads the run file in time blocks, stitches regions across
block edges (union–find on the boundary rows) and measures each event from a window of the
file that holds it; the catalogue is identical to the in-memory one, and peak memory is a few
blocks (or the longest event, if longer).
"""

from __future__ import annotations

import math
import os
import sys
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import xarray as xr
from scipy import ndimage

from labquake.data_schema import SchemaError, column_units, open_run, time_weights, validate_run
from labquake.data_schema.run import DEFAULT_TIME_ORIGIN

from . import _detect_kernels as K


@dataclass(frozen=True)
class DetectOptions:
    """Resolved detection options (see :func:`detect_events`)."""

    threshold: float
    threshold_off: float
    merge_samples: int = 0
    merge_stations: int = 0
    min_duration: float = 0.0
    min_extent: float = 0.0
    min_samples: int = 1
    min_stations: int = 1
    max_gap: int = 1
    connectivity: int = 2
    stress_window: int = 1
    max_rupture_velocity: float | None = None

    @property
    def margin(self) -> int:
        """Rows of context a block needs on each side for filling and merging."""
        return max(self.merge_samples, self.max_gap + 1) + 1


def _resolve_options(threshold, threshold_off, options) -> DetectOptions:
    known = set(DetectOptions.__dataclass_fields__) - {"threshold", "threshold_off"}
    unknown = set(options) - known - {"block_rows", "progress"}
    if unknown:
        import difflib

        name = sorted(unknown)[0]
        near = difflib.get_close_matches(name, sorted(known | {"block_rows", "progress"}), n=1)
        hint = f"; did you mean {near[0]!r}?" if near else ""
        raise TypeError(f"detect_events got an unknown option {name!r}{hint}")
    try:
        threshold = float(threshold)
    except (TypeError, ValueError):
        raise ValueError(f"threshold must be a number [m/s]; got {threshold!r}") from None
    if not np.isfinite(threshold) or threshold <= 0:
        raise ValueError(f"threshold must be a positive finite slip rate [m/s]; got {threshold!r}")
    off = threshold if threshold_off is None else float(threshold_off)
    if not np.isfinite(off) or off < 0 or off > threshold:
        raise ValueError(
            f"threshold_off must satisfy 0 <= threshold_off <= threshold={threshold!r} [m/s]; "
            f"got {threshold_off!r}"
        )
    opts = DetectOptions(
        threshold=threshold,
        threshold_off=off,
        **{k: v for k, v in options.items() if k not in ("block_rows", "progress")},
    )
    for name in ("merge_samples", "merge_stations", "max_gap"):
        value = getattr(opts, name)
        if int(value) != value or value < 0:
            raise ValueError(f"{name} must be a non-negative integer; got {value!r}")
    for name in ("min_samples", "min_stations", "stress_window"):
        value = getattr(opts, name)
        if int(value) != value or value < 1:
            raise ValueError(f"{name} must be a positive integer; got {value!r}")
    for name in ("min_duration", "min_extent"):
        value = getattr(opts, name)
        if not np.isfinite(value) or value < 0:
            raise ValueError(f"{name} must be a non-negative number (SI); got {value!r}")
    if opts.max_rupture_velocity is not None and not (
        opts.max_rupture_velocity > 0 and not np.isnan(opts.max_rupture_velocity)
    ):
        raise ValueError(
            "max_rupture_velocity must be a positive speed [m/s] (or None: the run's P-wave "
            f"speed); got {opts.max_rupture_velocity!r}"
        )
    if opts.connectivity not in (1, 2):
        raise ValueError(
            "connectivity must be 1 (edge neighbours) or 2 (edge and corner); "
            f"got {opts.connectivity!r}"
        )
    return opts


# ----------------------------------------------------------------------------- preprocessing
def _prepare(v_raw: np.ndarray, opts: DetectOptions, row0: int = 0):
    """Fill short NaN gaps; return (filled slip rate, original-NaN mask).  An infinite slip
    rate is refused (it would become an event of infinite peak rate and no moment)."""
    # (C order: the kernels are compiled for it, and a reversed or strided view, such as
    # ``ds.isel(x=slice(None, None, -1))``, would compile each of them again)
    v = np.ascontiguousarray(v_raw)
    if v.dtype.kind != "f":
        v = v.astype(np.float64)
    _refuse_infinite(v, "slip_rate", "slip rates", row0)
    nan_orig = np.isnan(v)
    if nan_orig.any():
        v = v.copy()  # the caller's array is never modified
        K.fill_short_gaps(v, opts.max_gap)
    return v, nan_orig


def _station_weights(x: np.ndarray) -> np.ndarray:
    """The stations' tributary lengths along the fault [m] (``time_weights``), and a unit
    weight for a record of one station, which has no length: its slip and stress drop are
    then the station's, its moment and energies NaN (:func:`detect_events`)."""
    return np.ones(1) if np.size(x) == 1 else time_weights(x)


def _refuse_infinite(a: np.ndarray, name: str, what: str, row0: int = 0) -> None:
    """Refuse an infinite sample of the variable ``name`` (a NaN one is a missing sample);
    ``row0``: the time index of ``a``'s first row."""
    inf = np.isinf(a)
    if inf.any():
        r, k = np.argwhere(inf)[0]
        raise ValueError(
            f"variable {name!r} is {float(a[r, k])!r} at time index {row0 + int(r)}, station "
            f"{int(k)} ({int(inf.sum())} infinite values); expected finite {what} or NaN for "
            "missing samples"
        )


def _masks(v: np.ndarray, opts: DetectOptions):
    """Grow mask and the grown (merge-dilated) mask used for labelling.

    Seeds (``v > threshold``) are not stored: the kernels test them on the slip rate.
    """
    with np.errstate(invalid="ignore"):
        off = v > opts.threshold_off
    grown = off
    if opts.merge_samples > 0 or opts.merge_stations > 0:
        # one-sided box dilation by (merge_samples, merge_stations): two regions are bridged
        # exactly when their gap is at most the tolerance, in either direction
        g = off.view(np.uint8)
        for axis, m in enumerate((opts.merge_samples, opts.merge_stations)):
            if m > 0:
                g = ndimage.maximum_filter1d(
                    g, size=m + 1, axis=axis, origin=_forward_origin(m), mode="constant"
                )
        grown = g.astype(bool)
    return off, grown


def _forward_origin(m: int) -> int:
    """``origin`` for which ``maximum_filter1d(size=m + 1)`` outputs max(input[i - m : i + 1]).

    Each input sample then spreads forward over the next m samples (checked in the tests).
    """
    return m // 2


def _structure(opts: DetectOptions) -> np.ndarray:
    return ndimage.generate_binary_structure(2, opts.connectivity)


# ------------------------------------------------------------------------------ measurement
def _boxes(objects, labels):
    """Bounding boxes (rows [r0, r1), columns [c0, c1)) of ``labels`` from find_objects."""
    n = len(labels)
    r0, r1, c0, c1 = (np.empty(n, np.int64) for _ in range(4))
    for k, lbl in enumerate(labels):
        rows, cols = objects[lbl - 1]
        r0[k], r1[k], c0[k], c1[k] = rows.start, rows.stop, cols.start, cols.stop
    return r0, r1, c0, c1


def _measure(v, tau, nan_orig, lab, labels, boxes, t, wt, x, wx, opts, at_start, at_end,
             tau_off=0):  # fmt: skip
    """Measure the events ``labels`` (with their bounding boxes) of a labelled window
    (``tau``'s row ``i + tau_off`` is ``v``'s row ``i``)."""
    out = np.empty((len(labels), K.N_FIELDS))
    if len(labels) == 0:
        return out
    has_tau = tau is not None
    K.measure_events(
        v, tau if has_tau else np.zeros((1, 1)), has_tau, lab, nan_orig, t, wt, x, wx,
        opts.threshold, opts.threshold_off,
        np.asarray(labels, np.int64), *boxes, at_start, at_end, out, int(tau_off),
        int(opts.stress_window),
    )  # fmt: skip
    return out


def _first_seed_pixels(lab: np.ndarray, v: np.ndarray, threshold: float):
    """Seeded labels, in label order, and the first seed pixel of each (raster order)."""
    rows, cols = K.first_seed_pixels(lab, v, threshold, int(lab.max(initial=0)))
    labels = np.flatnonzero(rows >= 0)
    return labels, rows[labels], cols[labels]


def _detect_array(v_raw, tau_raw, t, x, opts):
    """In-memory detection: returns the measurement matrix (one row per event) and the
    tally of :func:`_count_negative` on the filled slip rate."""
    v, nan_orig = _prepare(v_raw, opts)
    tally = _count_negative(v, opts)
    if not (t.size and x.size):
        return np.empty((0, K.N_FIELDS)), tally
    off, grown = _masks(v, opts)
    lab, _ = ndimage.label(grown, structure=_structure(opts))
    lab *= off  # only samples above threshold_off belong to events
    objects = ndimage.find_objects(lab)
    labels, _, _ = _first_seed_pixels(lab, v, opts.threshold)
    tau = None if tau_raw is None else np.ascontiguousarray(tau_raw)
    if tau is not None:
        _refuse_infinite(tau, "shear_stress", "stresses")
    return _measure(
        v, tau, nan_orig, lab, labels, _boxes(objects, labels), t, time_weights(t), x,
        _station_weights(x), opts, True, True,
    ), tally  # fmt: skip


# ------------------------------------------------------------------------------ chunked mode
# A block has a fixed cost whatever its size (reading it, labelling the buffer: about
# 0.4 ms on a 2-core machine): past this many blocks a run is slowed by them alone.
_MANY_BLOCKS = 10_000
_BLOCK_BYTES = 64e6  # slip rate per block of the suggested size [bytes]


def _warn_many_blocks(block_rows: int, nt: int, nx: int) -> None:
    """Warn (at once, before the long silent loop) when ``block_rows`` cuts the run into so
    many blocks that their fixed cost dominates, with a block size that would not."""
    n_blocks = -(-nt // block_rows)
    if n_blocks <= _MANY_BLOCKS:
        return
    suggest = min(nt, max(block_rows, int(_BLOCK_BYTES // (8 * max(nx, 1)))))
    if suggest <= block_rows:
        return  # as large as memory allows: many blocks, but not too small ones
    warnings.warn(
        f"detect_events: block_rows={block_rows} cuts the run's {nt} samples into {n_blocks} "
        f"blocks, each with a fixed cost (about 0.4 ms: {n_blocks * 4e-4:.0f} s for this run), "
        "and prints nothing while it runs off a terminal; block_rows="
        f"{suggest} ({suggest * max(nx, 1) * 8 / 1e6:.0f} MB of slip rate a block) finds the "
        "same events",
        UserWarning,
        stacklevel=3,
    )


def _read_rows(var: xr.DataArray, a: int, b: int) -> np.ndarray:
    return np.ascontiguousarray(var[a:b].values)


def _progress_bar(iterable, enabled: bool, **options):
    """``iterable`` itself, or with a tqdm bar when ``enabled``: a widget in a Jupyter
    notebook that has ipywidgets, else tqdm's text bar (on stderr).

    tqdm is imported here, when a bar is made, not with this module: ``tqdm.auto`` warns
    (``TqdmWarning``: "IProgress not found") as soon as it is imported in a Jupyter kernel
    without ipywidgets, whether or not a bar is ever shown.
    """
    if not enabled:
        return iterable
    from tqdm.std import tqdm

    if _notebook_widgets():
        from tqdm.notebook import tqdm
    return tqdm(iterable, **options)


def _notebook_widgets() -> bool:
    """Whether this is a Jupyter notebook's kernel that can show tqdm's widget bar: the
    conditions of ``tqdm.autonotebook`` (an ipykernel shell, not Qt console or Spyder),
    and ipywidgets importable (where ``tqdm.autonotebook`` would warn and fall back to
    the text bar)."""
    if "ipykernel.zmqshell" not in sys.modules:
        return False
    if any(key == "QT_API" or key.startswith("SPYDER") for key in os.environ):
        return False
    try:
        shell = sys.modules["IPython"].get_ipython().__class__.__name__.lower()
    except Exception:
        return False
    if "qt" in shell or "spyder" in shell:
        return False
    from tqdm.notebook import IProgress  # None without ipywidgets (no warning on import)

    return IProgress is not None


def _detect_chunked(ds, opts, block_rows, progress=False):
    """Streaming detection over time blocks of ``ds``, each row read once.

    A buffer holds the prepared rows from just before the earliest still-open region to the
    end of the current block.  After each block the buffer is labelled; regions that do not
    touch its last row are complete (they cannot grow into later rows) and are measured
    there, exactly as in memory; the buffer is then trimmed to one row before the earliest
    region that is still open.  Regions already measured, or cut by the buffer's first row,
    are skipped on later passes (keyed by their first seed pixel).
    """
    v_var = ds["slip_rate"]
    tau_var = ds["shear_stress"] if "shear_stress" in ds.variables else None
    t = np.asarray(ds["time"].values, np.float64)
    x = np.asarray(ds["x"].values, np.float64)
    wt_all, wx = time_weights(t), _station_weights(x)
    nt = t.size
    M = opts.margin
    struct = _structure(opts)
    buf = None  # dict of arrays for rows [buf0, b)
    buf0 = 0
    done: set[tuple[int, int]] = set()
    results = []
    n_negative = (0, 0.0, 0.0, 0)
    starts = range(0, nt, block_rows)
    bar = _progress_bar(starts, progress, desc="detect", unit="block", leave=False)
    for a in bar:
        b = min(a + block_rows, nt)
        ra, rb = max(a - M, 0), min(b + M, nt)
        v, nan_orig = _prepare(_read_rows(v_var, ra, rb), opts, row0=ra)
        off, grown = _masks(v, opts)
        crop = slice(a - ra, b - ra)
        n_negative = _add_negative(n_negative, _count_negative(v[crop], opts))
        block = {"v": v[crop], "nan": nan_orig[crop], "off": off[crop]}
        if grown is not off:  # without merging the grown mask is the grow mask itself
            block["grown"] = grown[crop]
        buf = block if buf is None else {k: np.concatenate([buf[k], block[k]]) for k in block}
        lab, _ = ndimage.label(buf.get("grown", buf["off"]), structure=struct)
        objects = ndimage.find_objects(lab)
        last = b == nt
        n_buf = b - buf0
        # regions touching the buffer's last row may grow into the next block: keep them,
        # and the row before the earliest of them (tau before the event)
        open_labels = set() if last else set(np.unique(lab[-1]).tolist()) - {0}
        keep_from = n_buf - 1
        for lbl in open_labels:
            keep_from = min(keep_from, max(objects[lbl - 1][0].start - 1, 0))
        lab *= buf["off"]
        labels, rows, cols = _first_seed_pixels(lab, buf["v"], opts.threshold)
        measure = []
        for lbl, r, c in zip(labels.tolist(), rows.tolist(), cols.tolist(), strict=True):
            key = (buf0 + r, c)
            if lbl in open_labels or key in done:
                continue
            if objects[lbl - 1][0].start == 0 and buf0 > 0:
                continue  # the tail of a region measured before the buffer was trimmed
            done.add(key)
            measure.append(lbl)
        if measure:
            r0, r1, c0, c1 = _boxes(objects, measure)
            # only the rows of these events (and one on each side) are needed, and only
            # they are read of the stress: quiet stretches of a run cost one field, not two
            s0, s1 = max(int(r0.min()) - 1, 0), min(int(r1.max()) + 1, n_buf)
            rows_ = slice(s0, s1)
            # the stress is read from the file: with its window on each side of the rows
            w = opts.stress_window
            ta, tb = max(buf0 + s0 - (w - 1), 0), min(buf0 + s1 + (w - 1), nt)
            tau = None if tau_var is None else _read_rows(tau_var, ta, tb)
            if tau is not None:  # (only the stress around events is read, and checked)
                _refuse_infinite(tau, "shear_stress", "stresses", row0=ta)
            out = _measure(
                buf["v"][rows_], tau, buf["nan"][rows_], lab[rows_], measure,
                (r0 - s0, r1 - s0, c0, c1), t[buf0 + s0 : buf0 + s1],
                wt_all[buf0 + s0 : buf0 + s1], x, wx, opts, buf0 + s0 == 0, buf0 + s1 == nt,
                tau_off=buf0 + s0 - ta,
            )  # fmt: skip
            results.append(out)
        if not last:
            buf = {k: arr[keep_from:] for k, arr in buf.items()}
            buf0 += keep_from
    if not results:
        return np.empty((0, K.N_FIELDS)), n_negative
    return np.concatenate(results, axis=0), n_negative


def _count_negative(v: np.ndarray, opts: DetectOptions) -> tuple:
    """Samples slipping faster than the threshold in the negative sense, with the fastest
    slip rate of each sense, and the samples without data left once short gaps are filled
    (``v`` is the filled slip rate): ``(count, fastest backwards (>= 0), fastest forwards,
    missing)``."""
    with np.errstate(invalid="ignore"):
        n = int(np.count_nonzero(v < -opts.threshold))
    finite = np.isfinite(v)
    missing = int(v.size - np.count_nonzero(finite))
    if missing == v.size:
        return n, 0.0, 0.0, missing
    f = v[finite]
    return n, max(0.0, -float(f.min())), max(0.0, float(f.max())), missing


def _add_negative(a: tuple, b: tuple) -> tuple:
    return a[0] + b[0], max(a[1], b[1]), max(a[2], b[2]), a[3] + b[3]


# a record slipping against the convention has its fastest slips backwards: they exceed the
# fastest forward ones by this factor before the sign is questioned (ringing and noise
# reach about the same speed both ways)
BACKWARD_PEAK_FACTOR = 1.5


def _warn_negative_sense(negative: tuple, n_event_samples: int, n_events: int,
                         opts: DetectOptions) -> None:  # fmt: skip
    """Warn when more samples slip faster than the threshold backwards than the events
    hold, and the fastest of them outpace the fastest forward slip by
    :data:`BACKWARD_PEAK_FACTOR`: the run's slip rate has the sign opposite to the
    convention (positive in the sense of loading), and its events are missed."""
    n_negative, back, forth, _ = negative
    if n_negative == 0 or n_negative <= n_event_samples:
        return
    if back < BACKWARD_PEAK_FACTOR * forth:
        return
    warnings.warn(
        f"detect_events: 'slip_rate' is below -threshold = {-opts.threshold:g} m/s at "
        f"{n_negative} samples, more than the {n_event_samples} samples of the {n_events} "
        f"event(s) detected above +threshold, and reaches {back:g} m/s backwards against "
        f"{forth:g} m/s forwards: the fault slips against the convention "
        "(slip_rate positive in the sense of loading, upper minus lower side), and events "
        "are only detected in that sense; if the run's sign is reversed, negate slip_rate "
        "(ds['slip_rate'] = -ds['slip_rate'], and shear_stress if it is reversed too)",
        UserWarning,
        stacklevel=3,
    )


# ---------------------------------------------------------------------------------- public
def detect_events(ds, threshold, threshold_off=None, **options) -> pd.DataFrame:
    """Detect slip events in a run (space–time hysteresis labelling) and measure them.

    Parameters
    ----------
    ds : xarray.Dataset or path
        Root group of a run file (from :func:`labquake.data_schema.open_run` or built in
        memory) with ``slip_rate(time, x)`` and optionally ``shear_stress(time, x)``; a path
        is opened with ``open_run``.
    threshold : float
        Slip rate that starts an event [m/s].
    threshold_off : float, optional
        Slip rate above which an event keeps growing [m/s]; default ``threshold``.
    merge_samples, merge_stations : int, default 0
        Regions separated by at most this many samples in time / stations along the fault
        are one event.
    min_duration, min_extent : float, default 0
        Drop events shorter than this [s] / narrower than this [m].
    min_samples, min_stations : int, default 1
        Drop events with fewer (time, x) samples / stations.
    max_gap : int, default 1
        NaN runs of at most this many samples at a station are filled by linear
        interpolation in time; longer runs are missing data (see the module notes).
    connectivity : {1, 2}, default 2
        2: samples touching by an edge or a corner are connected; 1: edges only.
    stress_window : int, default 1
        Samples averaged on each side of a station's span for the stress before and after
        it (stress drops, radiated energy): 1 takes the samples just before and after; a
        window of about one ringing period (e.g. 1 µs on a simulated sample) measures the
        static drop of short events in a ringing stress field.
    max_rupture_velocity : float, optional
        A fitted rupture velocity above this [m/s] is not resolved by the stations and
        sampling (a front cannot outrun the P wave): it is reported as NaN with
        ``rupture_velocity_unresolved`` True.  Default: the run's P-wave speed
        (:func:`p_wave_speed`), no limit when the run does not say it.  A fit whose 95 %
        interval is unbounded or wider than a factor 2 (the front crossed the stations
        within a few samples) is unresolved too, whatever this limit.
    block_rows : int, optional
        Chunked mode: process the file in time blocks of this many rows (for runs larger
        than memory; the result equals the in-memory one).  Each block has a fixed cost
        (about 0.4 ms): a value that cuts the run into more than 10 000 blocks where
        larger ones would fit in 64 MB is warned about, with that size.
    progress : bool, default False
        Show a progress bar over blocks in chunked mode (tqdm: a widget in a Jupyter
        notebook with ipywidgets, else a text bar on stderr).

    Returns
    -------
    pandas.DataFrame
        One row per event ordered by ``t_start`` (ties by ``x_min``), with the contract
        columns plus ``energy_heat``, ``n_stations``, ``n_samples``, ``gap``,
        ``rupture_velocity_unresolved``, ``rupture_velocity_min`` and
        ``rupture_velocity_max`` (its 95 % confidence interval, unresolved fronts too:
        :func:`labquake.catalog.rupture_velocity_interval`);
        ``attrs["units"]`` maps columns to units and ``attrs`` also records the thresholds,
        ``shear_modulus``, ``out_of_plane_width`` (the width the moment and Mw are for,
        stated in ``magnitude_basis``) and ``time_origin`` of the run.
        Stress and energy columns are NaN when the run has no ``shear_stress``.

    Warns
    -----
    UserWarning
        When more samples slip faster than ``threshold`` in the negative sense than the
        events hold: the slip rate's sign is opposite to the convention (positive in the
        sense of loading), and events are detected in that sense only.  When the run
        file's ``status`` is not ``"complete"`` (a run still being written or killed, one
        stopped to be resumed, one that failed): the catalogue is of its record so far,
        and ``attrs["run_status"]`` says so in every file written from it.
    """
    block_rows = options.get("block_rows")
    opts = _resolve_options(threshold, threshold_off, options)
    if isinstance(ds, str | Path):
        ds = open_run(ds)
    else:
        validate_run(ds)
    if "slip_rate" not in ds.variables:
        raise SchemaError(
            "the run has no fault: variable 'slip_rate' (time, x) is required for event detection"
        )
    G = float(ds.attrs["shear_modulus"])
    W = float(ds.attrs["out_of_plane_width"])
    t = np.asarray(ds["time"].values, np.float64)
    x = np.asarray(ds["x"].values, np.float64)
    status = ds.attrs.get("status")
    _warn_unfinished(status, t)
    if t.size == 1:
        raise ValueError(
            "the run has one time sample: event detection needs at least two (an event's "
            "slip is its slip rate integrated over time)"
        )
    if x.size == 1:
        warnings.warn(
            "the run has one station: events have no along-fault extent, so their moment, "
            "magnitude and energies are NaN; their slip and stress drop are the station's",
            UserWarning, stacklevel=2,
        )  # fmt: skip
    for key, limit, what in (("merge_samples", t.size, "samples"), ("merge_stations", x.size,
                                                                     "stations")):  # fmt: skip
        value = getattr(opts, key)
        if value > max(limit, 1):
            raise ValueError(
                f"{key} is {value!r}; expected at most the run's {limit} {what} (a merge "
                "tolerance wider than the run merges everything and costs its size squared)"
            )
    if block_rows is not None:
        if int(block_rows) != block_rows or block_rows < 1:
            raise ValueError(f"block_rows must be a positive integer; got {block_rows!r}")
        _warn_many_blocks(int(block_rows), t.size, x.size)
        m, n_negative = _detect_chunked(ds, opts, int(block_rows),
                                        bool(options.get("progress", False)))  # fmt: skip
    else:
        v = np.asarray(ds["slip_rate"].values)
        if v.size and np.isnan(v).all():
            warnings.warn(
                "variable 'slip_rate' is NaN everywhere: no sample to detect events in",
                UserWarning, stacklevel=2,
            )  # fmt: skip
        tau = np.asarray(ds["shear_stress"].values) if "shear_stress" in ds.variables else None
        m, n_negative = _detect_array(v, tau, t, x, opts)
    _warn_negative_sense(n_negative, int(m[:, K.F_NSAMP].sum()), len(m), opts)
    vr_max = opts.max_rupture_velocity
    if vr_max is None:
        vr_max = p_wave_speed(ds.attrs)
    if x.size == 1:  # (a unit weight measured the one station: no length, no moment)
        m[:, [K.F_POTENCY, K.F_ER, K.F_EG, K.F_ED, K.F_EH]] = np.nan
    events = _to_frame(m, G, W, opts, np.inf if vr_max is None else float(vr_max))
    events.attrs.update(
        {
            "units": column_units(events.columns),
            "threshold": opts.threshold,
            "threshold_off": opts.threshold_off,
            # station-samples without data (NaN runs longer than max_gap): never searched
            "missing_samples": int(n_negative[3]),
            # the fastest forward slip rate searched: with no event, whether any sample
            # reached the threshold at all
            "record_peak_slip_rate": float(n_negative[2]),
            "max_gap": int(opts.max_gap),
            "max_rupture_velocity": math.inf if vr_max is None else float(vr_max),
            "shear_modulus": G,
            "out_of_plane_width": W,
            "magnitude_basis": f"Mw of moment = shear_modulus x out_of_plane_width x integral "
            f"of slip dx, with out_of_plane_width = {W:g} m",
            "time_origin": str(ds.attrs.get("time_origin", DEFAULT_TIME_ORIGIN)),
            "source": str(ds.attrs.get("source", "")),
            # the run it was detected from (data_schema.check_catalogue_of_run compares it)
            **({"run_id": str(ds.attrs["run_id"])} if "run_id" in ds.attrs else {}),
            **({} if status is None else {"run_status": str(status)}),
            "schema_version": "1",
        }
    )
    return events


def _warn_unfinished(status, t: np.ndarray) -> None:
    """The warning of a catalogue made from a run file that is not complete."""
    if status is None or str(status) == "complete":
        return
    status = str(status)
    end = f"t = {t[-1]:.6g} s" if t.size else "its first sample"
    if status == "running":
        why = ("a run still being written, or one whose writer was killed: "
               "`labquake simulate --resume RUN` continues it")  # fmt: skip
    elif status == "stopped":
        why = "a run stopped to be resumed: `labquake simulate --resume RUN` continues it"
    elif status.startswith("failed"):
        why = "a run that failed; the events near its end may be the failure's"
    else:
        why = "not one the contract knows: running, stopped, complete or failed: <reason>"
    warnings.warn(
        f"the run file's status is {status!r} ({why}): the catalogue covers its record up "
        f"to {end} only, and attrs['run_status'] says so",
        UserWarning,
        stacklevel=3,
    )


def p_wave_speed(attrs) -> float | None:
    """The plane-strain P-wave speed of a run's continuum [m/s], or None when it does not say.

    From the attribute ``p_wave_speed`` where there is one, else from ``shear_modulus``,
    ``density`` and the Poisson ratio (the attribute ``poisson_ratio``, or the key of the
    resolved scene in ``config``): :math:`c_P = \\sqrt{2G(1-\\nu) / ((1-2\\nu)\\rho)}`.
    """
    if "p_wave_speed" in attrs:
        return float(attrs["p_wave_speed"])
    nu = attrs.get("poisson_ratio")
    if nu is None and "config" in attrs:
        import tomllib

        try:
            nu = tomllib.loads(str(attrs["config"])).get("poisson_ratio")
        except tomllib.TOMLDecodeError:
            nu = None
    try:
        G, rho, nu = float(attrs["shear_modulus"]), float(attrs["density"]), float(nu)
    except (KeyError, TypeError, ValueError):
        return None
    if not (G > 0 and rho > 0 and -1.0 < nu < 0.5):
        return None
    return math.sqrt(2.0 * G * (1.0 - nu) / ((1.0 - 2.0 * nu) * rho))


def moment_magnitude(moment):
    """Mw = 2/3 (log10 M0 - 9.1), M0 in N·m (Hanks & Kanamori 1979; IASPEI)."""
    with np.errstate(divide="ignore"):
        return (2.0 / 3.0) * (np.log10(np.asarray(moment, dtype=np.float64)) - 9.1)


_CUTS = ((K.TRUNC_RECORD_START, "record start"), (K.TRUNC_RECORD_END, "record end"),
         (K.TRUNC_FIRST_STATION, "first station"), (K.TRUNC_LAST_STATION, "last station"),
         (K.TRUNC_GAP, "gap"))  # fmt: skip


def truncated_by(flags) -> np.ndarray:
    """What cuts each event, as the catalogue's ``truncated_by`` says it: the record's
    start or end, the first or last station, a long gap (missing samples), joined by
    ", "; "none" for an event that nothing cuts."""
    flags = np.asarray(flags).astype(np.int64)
    out = np.empty(flags.size, dtype=object)
    for k, f in enumerate(flags.tolist()):
        out[k] = ", ".join(name for bit, name in _CUTS if f & bit) or "none"
    return out


VELOCITY_CONFIDENCE = 0.95
"""Confidence of the interval ``[rupture_velocity_min, rupture_velocity_max]``."""

MAX_VELOCITY_SPREAD = 2.0
"""A rupture velocity is resolved when its interval's bounds are within this factor."""


def rupture_velocity_interval(vr, slowness, slowness_se, n_stations, vr_max=math.inf):
    """The rupture velocity a catalogue reports, its confidence interval and whether the
    stations and sampling resolve it.

    The front's arrival times are fitted against hypocentral distance: slowness s with
    standard error σ (the arrivals' scatter about the line, never less than the
    sampling's, dt/√12), over n stations.  With k the Student-t quantile of
    ``VELOCITY_CONFIDENCE`` (0.95) on n − 2 degrees of freedom, the speed lies in
    ``[1/(s + kσ), 1/(s − kσ)]``: no lower bound where s ≤ 0 (the arrivals do not run
    away from the hypocentre), no upper bound where s − kσ ≤ 0 (the front crossed the
    stations within the sampling's resolution).  The speed is *resolved* where both
    bounds exist within a factor ``MAX_VELOCITY_SPREAD`` (2) of each other and it does not
    exceed ``vr_max`` (the P-wave speed: no front outruns it).

    Returns
    -------
    rupture_velocity, rupture_velocity_min, rupture_velocity_max, resolved : ndarray
        The speed (NaN unless resolved), the bounds (NaN where there is none) [m/s], and
        the flag.
    """
    from scipy.stats import t as student_t

    s = np.asarray(slowness, float)
    se = np.asarray(slowness_se, float)
    n = np.asarray(n_stations, float)
    fitted = np.isfinite(s) & (n >= 3)
    k = student_t.ppf(0.5 + VELOCITY_CONFIDENCE / 2, np.maximum(n - 2, 1))
    with np.errstate(divide="ignore", invalid="ignore"):
        lo = np.where(fitted & (s > 0), 1.0 / (s + k * se), np.nan)
        hi = np.where(fitted & (s - k * se > 0), 1.0 / (s - k * se), np.nan)
        resolved = (np.isfinite(lo) & np.isfinite(hi) & (hi <= MAX_VELOCITY_SPREAD * lo)
                    & np.isfinite(vr) & (np.asarray(vr, float) <= vr_max))  # fmt: skip
    return np.where(resolved, vr, np.nan), lo, hi, resolved


def _to_frame(m: np.ndarray, G: float, W: float, opts: DetectOptions,
              vr_max: float = math.inf) -> pd.DataFrame:  # fmt: skip
    potency = m[:, K.F_POTENCY]
    moment = G * W * potency
    vr, lo, hi, resolved = rupture_velocity_interval(
        m[:, K.F_VR], m[:, K.F_SLOW], m[:, K.F_SLOW_SE], m[:, K.F_NSTA], vr_max)
    unresolved = np.isfinite(m[:, K.F_SLOW]) & ~resolved
    df = pd.DataFrame(
        {
            "t_start": m[:, K.F_T_START],
            "t_end": m[:, K.F_T_END],
            "duration": m[:, K.F_T_END] - m[:, K.F_T_START],
            "t_hypo": m[:, K.F_T_HYPO],
            "x_hypo": m[:, K.F_X_HYPO],
            "x_min": m[:, K.F_X_MIN],
            "x_max": m[:, K.F_X_MAX],
            "extent": m[:, K.F_X_MAX] - m[:, K.F_X_MIN],
            "slip_mean": m[:, K.F_SLIP_MEAN],
            "slip_max": m[:, K.F_SLIP_MAX],
            "peak_slip_rate": m[:, K.F_PEAK],
            "moment": moment,
            "magnitude": moment_magnitude(np.where(moment > 0, moment, np.nan)),
            "stress_drop": m[:, K.F_DSA],
            "stress_drop_energy": m[:, K.F_DSE],
            "energy_radiated": W * m[:, K.F_ER],
            "energy_fracture": W * m[:, K.F_EG],
            "energy_dissipated": W * m[:, K.F_ED],
            "rupture_velocity": np.where(resolved, vr, np.nan),
            "truncated": m[:, K.F_TRUNC] > 0.5,
            "energy_heat": W * m[:, K.F_EH],
            "n_stations": m[:, K.F_NSTA].astype(np.int64),
            "n_samples": m[:, K.F_NSAMP].astype(np.int64),
            "gap": m[:, K.F_GAP] > 0.5,
            "rupture_velocity_unresolved": unresolved,
            "rupture_velocity_min": lo,
            "rupture_velocity_max": hi,
            "truncated_by": truncated_by(m[:, K.F_TRUNC]),
        }
    )
    keep = (
        (df["duration"] >= opts.min_duration)
        & (df["extent"] >= opts.min_extent)
        & (df["n_samples"] >= opts.min_samples)
        & (df["n_stations"] >= opts.min_stations)
    )
    df = df[keep].sort_values(["t_start", "x_min", "t_hypo"], kind="stable").reset_index(drop=True)
    df.insert(0, "event_id", np.arange(len(df), dtype=np.int64))
    return df
