"""The catalogue table: one row per slip event, SI units, units in ``attrs["units"]``.

The columns are those of the public contract (docs/formats.md); labquake adds a few
(``n_stations``, ``n_samples``, ``energy_heat``, ``gap``,
``rupture_velocity_unresolved``, ``rupture_velocity_min``, ``rupture_velocity_max``,
``truncated_by``),
clustering adds the family
columns, and a catalogue read from other tools' QuakeML has the standard QuakeML fields
(:data:`QUAKEML_COLUMNS`: geographic position, exact origin time, magnitude type, event
type, resource identifiers), which are optional and checked when present.
:func:`validate_catalog` checks a table against this schema and raises
:class:`~labquake.data_schema.SchemaError` naming the column, the value found and what was
expected.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import pandas as pd

from .errors import SchemaError


@dataclass(frozen=True)
class Column:
    """One catalogue column: name, numpy dtype kind, unit and meaning."""

    name: str
    kind: str  # "i" integer, "f" float, "b" bool, "O" string
    units: str
    long_name: str


EVENT_COLUMNS: tuple[Column, ...] = (
    Column("event_id", "i", "1", "event index, 0..N-1 in order of t_start"),
    Column("t_start", "f", "s", "time of the first sample of the event"),
    Column("t_end", "f", "s", "time of the last sample of the event"),
    Column("duration", "f", "s", "t_end - t_start"),
    Column("t_hypo", "f", "s", "hypocentral time (first exceedance of the threshold)"),
    Column("x_hypo", "f", "m", "hypocentral along-fault position"),
    Column("x_min", "f", "m", "first station of the event"),
    Column("x_max", "f", "m", "last station of the event"),
    Column("extent", "f", "m", "x_max - x_min"),
    Column("slip_mean", "f", "m", "mean event slip over the stations that slipped"),
    Column("slip_max", "f", "m", "largest event slip at a station"),
    Column("peak_slip_rate", "f", "m/s", "largest slip rate in the event"),
    Column("moment", "f", "N m", "seismic moment G W integral of slip dx"),
    Column("magnitude", "f", "1", "moment magnitude Mw = 2/3 (log10 M0 - 9.1)"),
    Column("stress_drop", "f", "Pa", "mean stress drop over the rupture (delta sigma_A)"),
    Column("stress_drop_energy", "f", "Pa", "slip-weighted stress drop (delta sigma_E)"),
    Column("energy_radiated", "f", "J", "radiated energy E_R"),
    Column("energy_fracture", "f", "J", "breakdown (fracture) energy E_G"),
    Column(
        "energy_dissipated", "f", "J", "dissipated energy E_D = integral of tau V dt dx, times W"
    ),
    Column(
        "rupture_velocity", "f", "m/s", "fit of front arrival time against hypocentral distance"
    ),
    Column("truncated", "b", "1", "touches the start or end of the record or of the fault"),
)
"""Columns every catalogue has (contract v1), in order."""

EXTRA_EVENT_COLUMNS: tuple[Column, ...] = (
    Column("energy_heat", "f", "J", "frictional heat E_H = integral of tau_min delta dx, times W"),
    Column("n_stations", "i", "1", "number of stations in the event"),
    Column("n_samples", "i", "1", "number of (time, station) samples in the event"),
    Column("gap", "b", "1", "the event touches missing (NaN) samples"),
    Column("rupture_velocity_unresolved", "b", "1",
           "a front was fitted but the stations and sampling do not resolve its speed, or "
           "it exceeded max_rupture_velocity: rupture_velocity is NaN"),
    Column("rupture_velocity_min", "f", "m/s",
           "lower bound of the front's speed, 95 % confidence (NaN: none)"),
    Column("rupture_velocity_max", "f", "m/s",
           "upper bound of the front's speed, 95 % confidence (NaN: none)"),
    Column("truncated_by", "O", "",
           "what cuts a truncated event: record start, record end, first station, last "
           "station, gap (joined by ', '); 'none' when not truncated"),
)
"""labquake extensions written by :func:`labquake.catalog.detect_events`."""

FAMILY_COLUMNS: tuple[Column, ...] = (
    Column("family_id", "i", "1", "family (cluster) index"),
    Column("role", "O", "", "mainshock, foreshock, aftershock or isolated"),
    Column("parent_id", "i", "1", "event_id of the nearest-neighbour parent, -1 for none"),
)
"""Columns added by :func:`labquake.catalog.cluster_events`."""

QUAKEML_COLUMNS: tuple[Column, ...] = (
    Column("origin_time_ns", "i", "ns", "origin time, nanoseconds since 1970-01-01T00:00:00Z"),
    Column("latitude", "f", "degrees_north", "origin latitude (WGS84)"),
    Column("longitude", "f", "degrees_east", "origin longitude (WGS84)"),
    Column("depth", "f", "m", "origin depth below sea level (NaN: none given)"),
    Column("magnitude_type", "O", "", "type of 'magnitude' as the source gives it (ML, mb, ...)"),
    Column("event_type", "O", "", "QuakeML event type (earthquake, quarry blast, ...)"),
    Column("resource_id", "O", "", "QuakeML resource identifier of the event"),
    Column("origin_id", "O", "", "resource identifier of the origin"),
    Column("magnitude_id", "O", "", "resource identifier of the magnitude"),
    Column("focal_mechanism_id", "O", "", "resource identifier of the focal mechanism"),
    Column("moment_tensor_id", "O", "", "resource identifier of the moment tensor"),
)
"""Standard QuakeML fields, from :func:`labquake.catalog.read_quakeml` of other tools' files.

With a ``magnitude_type`` column, ``magnitude`` is of the type its row gives (none given
where that is missing); without one it is Mw.  Missing text is NaN.
"""

ROLES = ("mainshock", "foreshock", "aftershock", "isolated")

_ALL = {c.name: c for c in EVENT_COLUMNS + EXTRA_EVENT_COLUMNS + FAMILY_COLUMNS + QUAKEML_COLUMNS}


def column_units(columns=None) -> dict[str, str]:
    """Return ``{column: unit}`` for the known columns among ``columns`` (all if None)."""
    names = list(_ALL) if columns is None else [c for c in columns if c in _ALL]
    return {name: _ALL[name].units for name in names}


def empty_catalog(extra: bool = True) -> pd.DataFrame:
    """An empty catalogue with the right columns, dtypes and ``attrs["units"]``."""
    cols = EVENT_COLUMNS + (EXTRA_EVENT_COLUMNS if extra else ())
    data = {c.name: pd.Series([], dtype=_dtype(c.kind)) for c in cols}
    df = pd.DataFrame(data)
    df.attrs["units"] = column_units(df.columns)
    return df


def _is_text(values: pd.Series) -> bool:
    if values.dtype.kind in "OSU" or isinstance(values.dtype, pd.StringDtype):
        return True
    return values.dtype.kind == "f" and bool(values.isna().all())  # all missing


def _dtype(kind: str):
    return {"i": np.int64, "f": np.float64, "b": np.bool_, "O": object}[kind]


def validate_catalog(events: pd.DataFrame, families: bool | None = None) -> None:
    """Check a catalogue table against the schema.

    Parameters
    ----------
    events : pandas.DataFrame
        The table (from :func:`labquake.catalog.detect_events` or a reader).
    families : bool, optional
        Require the family columns (True), forbid nothing (None, the default: checked when
        present), or ignore them (False).

    Raises
    ------
    SchemaError
        Naming the column and what was wrong; a duplicated ``event_id`` and an event whose
        ``t_end`` precedes its ``t_start`` name the event
        (``labquake.data_schema.catalog.check_rows``).

    Warns
    -----
    UserWarning
        Rows that repeat an earlier event exactly under another id
        (``labquake.data_schema.catalog.duplicate_events``).
    """
    if not isinstance(events, pd.DataFrame):
        raise SchemaError(f"catalogue must be a pandas.DataFrame; got {type(events).__name__}")
    required = list(EVENT_COLUMNS)
    if families:
        required += list(FAMILY_COLUMNS)
    missing = [c.name for c in required if c.name not in events.columns]
    if missing:
        raise SchemaError(f"catalogue is missing column(s) {missing}")
    units = events.attrs.get("units")
    if not isinstance(units, dict):
        raise SchemaError("catalogue has no attrs['units'] mapping column -> unit")
    check = list(EVENT_COLUMNS) + list(EXTRA_EVENT_COLUMNS) + list(QUAKEML_COLUMNS)
    if families is not False:
        check += list(FAMILY_COLUMNS)
    for col in check:
        if col.name not in events.columns:
            continue
        values = events[col.name]
        kind = values.dtype.kind
        if col.kind == "f" and kind not in "fiu":
            raise SchemaError(f"column {col.name!r} has dtype {values.dtype}; expected float")
        if col.kind == "i" and kind not in "iu":
            raise SchemaError(f"column {col.name!r} has dtype {values.dtype}; expected integer")
        if col.kind == "b" and kind != "b":
            raise SchemaError(f"column {col.name!r} has dtype {values.dtype}; expected bool")
        if col.kind == "O" and col.name != "role" and not _is_text(values):
            raise SchemaError(
                f"column {col.name!r} has dtype {values.dtype}; expected strings (missing: NaN)"
            )
        if units.get(col.name) != col.units:
            raise SchemaError(
                f"column {col.name!r} has units {units.get(col.name)!r} in attrs['units']; "
                f"expected {col.units!r}"
            )
    n = len(events)
    check_rows(events)
    check_consistency(events)
    ids = events["event_id"].to_numpy()
    if not np.array_equal(ids, np.arange(n)):
        raise SchemaError("column 'event_id' must be 0..N-1 in row order")
    t_start = events["t_start"].to_numpy(float)
    if n > 1 and np.any(np.diff(t_start) < 0):
        i = int(np.flatnonzero(np.diff(t_start) < 0)[0]) + 1
        raise SchemaError(
            f"rows must be ordered by 't_start'; row {i} has t_start={float(t_start[i])!r}"
        )
    if "role" in events.columns and families is not False:
        roles = set(events["role"].unique()) - set(ROLES)
        if roles:
            raise SchemaError(
                f"column 'role' has value(s) {sorted(roles)}; expected one of {ROLES}"
            )
    if {"parent_id", "family_id"} <= set(events.columns) and families is not False:
        _check_family_tree(events)
    message = duplicate_events(events)
    if message is not None:
        warnings.warn(f"validate_catalog: {message}", UserWarning, stacklevel=2)


def _check_family_tree(events: pd.DataFrame) -> None:
    """``parent_id`` is -1 or another event of the table, of the same family."""
    ids = events["event_id"].to_numpy(np.int64)
    parent = events["parent_id"].to_numpy(np.int64)
    family = events["family_id"].to_numpy(np.int64)
    row_of = {int(e): i for i, e in enumerate(ids)}
    for i in np.flatnonzero(parent != -1):
        p = int(parent[i])
        if p == ids[i]:
            what = "the event itself"
        elif p not in row_of:
            what = "no event of the catalogue"
        elif family[row_of[p]] != family[i]:
            what = (f"an event of family {int(family[row_of[p]])}, not of its own family "
                    f"{int(family[i])}")  # fmt: skip
        else:
            continue
        raise SchemaError(
            f"{_event_name(events, int(i))}: 'parent_id' = {p} names {what}; expected -1 or "
            "the event_id of its parent in its family"
        )


# what makes two rows the same event: its times, its position and extent, its size
_SAME_EVENT = ("t_start", "t_end", "t_hypo", "origin_time_ns", "x_hypo", "x_min", "x_max",
               "latitude", "longitude", "depth", "magnitude", "moment")  # fmt: skip


def check_rows(events: pd.DataFrame, where: str = "") -> None:
    """The row checks of every catalogue, read, written or built: ``event_id`` unique, no
    event that ends before it starts, and :func:`check_values` (the columns that are
    there).

    Raises
    ------
    SchemaError
        Naming the first duplicated ``event_id`` and how many ids are duplicated, the
        first event whose ``t_end`` precedes its ``t_start``, with both values, or the
        first event that breaks :func:`check_values`.
    """
    if "event_id" in events.columns:
        ids = events["event_id"]
        repeated = ids[ids.duplicated(keep=False)]
        if len(repeated):
            first = _plain(repeated.iloc[0])
            rows = np.flatnonzero((ids == first).to_numpy()).tolist()
            shown = rows if len(rows) <= 5 else [*rows[:5], "..."]
            n_ids = int(repeated.nunique())
            more = f"; {n_ids} ids are duplicated" if n_ids > 1 else ""
            raise SchemaError(
                f"{where}column 'event_id': event_id {first!r} appears {len(rows)} times "
                f"(rows {shown}){more}; expected one row per event_id (two catalogues "
                "concatenated? renumber the events or drop the copies)"
            )
    if {"t_start", "t_end"} <= set(events.columns):
        t0 = events["t_start"].to_numpy(float)
        t1 = events["t_end"].to_numpy(float)
        bad = np.flatnonzero(t1 < t0)  # (NaN compares False: a missing end is no error)
        if bad.size:
            i = int(bad[0])
            name = _event_name(events, i)
            more = f" ({bad.size} events in all)" if bad.size > 1 else ""
            raise SchemaError(
                f"{where}{name}: 't_end' = {float(t1[i])!r} s precedes 't_start' = "
                f"{float(t0[i])!r} s{more}; expected t_end >= t_start"
            )
    check_values(events, where)


# Mw from the seismic moment (Hanks & Kanamori): what a catalogue's magnitude is
def moment_magnitude(moment):
    return (2.0 / 3.0) * (np.log10(moment) - 9.1)


def _fail(events: pd.DataFrame, where: str, i: int, text: str, count: int):
    more = f" ({count} events in all)" if count > 1 else ""
    raise SchemaError(f"{where}{_event_name(events, i)}: {text}{more}")


# the columns that are finite in every event, and those >= 0 where measured (NaN: not)
_FINITE = ("t_start", "t_end", "t_hypo", "x_hypo", "x_min", "x_max")
_NOT_NEGATIVE = (("slip_mean", "m"), ("slip_max", "m"), ("peak_slip_rate", "m/s"),
                 ("moment", "N m"))  # fmt: skip


def check_values(events: pd.DataFrame, where: str = "") -> None:
    """The values every statistic relies on, in the columns that are there: an event's
    times and positions finite, its slips, peak slip rate and moment >= 0 (or NaN where
    they could not be measured).

    Raises
    ------
    SchemaError
        Naming the first event that breaks one, the value and what was expected.
    """
    for name in _FINITE:
        if name in events.columns:
            v = events[name].to_numpy(float)
            bad = np.flatnonzero(~np.isfinite(v))
            if bad.size:
                _fail(events, where, int(bad[0]), f"{name!r} is {float(v[bad[0]])!r}; "
                      "expected a finite value", bad.size)  # fmt: skip
    for name, unit in _NOT_NEGATIVE:
        if name in events.columns:
            v = events[name].to_numpy(float)
            bad = np.flatnonzero((v < 0) | np.isinf(v))
            if bad.size:
                _fail(events, where, int(bad[0]), f"{name!r} = {float(v[bad[0]])!r} {unit}; "
                      "expected a finite value >= 0 (or NaN where it cannot be measured)",
                      bad.size)  # fmt: skip


def check_consistency(events: pd.DataFrame, where: str = "") -> None:
    """What the contract's columns say of each other: the times and positions of an event
    finite and ordered (``x_min <= x_hypo <= x_max``, ``t_start <= t_hypo <= t_end``),
    ``duration = t_end - t_start``, a moment >= 0 and ``magnitude`` its Mw.

    Raises
    ------
    SchemaError
        Naming the first event that breaks one, the values and what was expected (a
        magnitude equal to the moment, a NaN start, an event outside its own extent are
        numbers that would mislead every statistic, not a format error).
    """
    def col(name):
        return events[name].to_numpy(float)

    def fail(i, text, count):
        _fail(events, where, i, text, count)

    check_values(events, where)
    t0, t1, th = col("t_start"), col("t_end"), col("t_hypo")
    x0, x1, xh = col("x_min"), col("x_max"), col("x_hypo")

    def outside(v, lo, hi, name, unit, span):
        return lambda i: (f"{name!r} = {float(v[i])!r} {unit} is outside its {span} = "
                          f"[{float(lo[i])!r}, {float(hi[i])!r}] {unit}")  # fmt: skip

    for bad, text in (
        (x1 < x0, lambda i: f"'x_max' = {float(x1[i])!r} m is below 'x_min' = "
                            f"{float(x0[i])!r} m"),
        ((th < t0) | (th > t1), outside(th, t0, t1, "t_hypo", "s", "[t_start, t_end]")),
        ((xh < x0) | (xh > x1), outside(xh, x0, x1, "x_hypo", "m", "[x_min, x_max]")),
    ):  # fmt: skip
        rows = np.flatnonzero(bad)
        if rows.size:
            fail(int(rows[0]), text(int(rows[0])), rows.size)
    for name, a, b, unit in (("duration", t0, t1, "s"), ("extent", x0, x1, "m")):
        # (a duration or extent in another unit than its ends' is off by a factor of 1000)
        span = col(name)
        scale = np.maximum(np.abs(a), np.abs(b))
        rows = np.flatnonzero(~(np.abs(span - (b - a)) <= 1e-9 * scale + 1e-300))
        if rows.size:
            i = int(rows[0])
            ends = "t_end - t_start" if name == "duration" else "x_max - x_min"
            fail(i, f"{name!r} = {float(span[i])!r} {unit} but {ends} = "
                 f"{float(b[i] - a[i])!r} {unit}; expected them equal", rows.size)  # fmt: skip
    if "truncated_by" in events.columns:  # (written with 'truncated': the two agree)
        said = events["truncated_by"].to_numpy(object)
        known = np.array([isinstance(v, str) for v in said], bool)
        cut = np.array([v != "none" for v in said], bool)
        rows = np.flatnonzero(known & (cut != events["truncated"].to_numpy(bool)))
        if rows.size:
            i = int(rows[0])
            fail(i, f"'truncated_by' = {said[i]!r} but 'truncated' = "
                 f"{bool(events['truncated'].iloc[i])}; expected 'none' exactly where the "
                 "event is not truncated", rows.size)  # fmt: skip
    s_mean, s_max = col("slip_mean"), col("slip_max")
    rows = np.flatnonzero(s_max < s_mean * (1 - 1e-12))  # (NaN compares False)
    if rows.size:
        i = int(rows[0])
        fail(i, f"'slip_max' = {float(s_max[i])!r} m is below 'slip_mean' = "
             f"{float(s_mean[i])!r} m; expected the largest station's slip >= their mean",
             rows.size)  # fmt: skip
    moment, magnitude = col("moment"), col("magnitude")
    with np.errstate(divide="ignore", invalid="ignore"):
        mw = moment_magnitude(moment)
    both = np.isfinite(mw) & np.isfinite(magnitude)
    rows = np.flatnonzero(both & ~(np.abs(magnitude - mw) <= 1e-6))
    if rows.size:
        i = int(rows[0])
        fail(i, f"'magnitude' = {float(magnitude[i])!r} but the moment {float(moment[i])!r} "
             f"N m is Mw {mw[i]:.6g}; expected the moment magnitude 2/3 (log10 M0 - 9.1) (a "
             "magnitude column holding moments?)", rows.size)  # fmt: skip
    rows = np.flatnonzero(np.isfinite(mw) & ~np.isfinite(magnitude))
    if rows.size:
        i = int(rows[0])
        fail(i, f"'magnitude' is {float(magnitude[i])!r} but the moment {float(moment[i])!r} "
             f"N m is Mw {mw[i]:.6g}; expected its moment magnitude (NaN only for a moment "
             "of 0 or NaN)", rows.size)  # fmt: skip


def duplicate_events(events: pd.DataFrame) -> str | None:
    """Say which rows are exact copies of an earlier event (the same time, position and
    magnitude, under other ids), or None when there are none.

    Such copies are well-formed rows (two agencies' reports of one earthquake, a
    catalogue appended to itself), so they are warned about, not refused; but no
    detection makes two events of one hypocentre sample, and clustering takes each copy
    as the nearest neighbour of its original at zero time and distance.
    """
    subset = [c for c in _SAME_EVENT if c in events.columns]
    if not ({"t_start", "t_hypo", "origin_time_ns"} & set(subset)) or len(events) < 2:
        return None
    copies = events.duplicated(subset=subset, keep="first").to_numpy()
    if not copies.any():
        return None
    j = int(np.flatnonzero(copies)[0])
    same = (events[subset].iloc[:j] == events[subset].iloc[j]) | (
        events[subset].iloc[:j].isna() & events[subset].iloc[j].isna()
    )
    i = int(np.flatnonzero(same.all(axis=1).to_numpy())[0])
    return (
        f"{int(copies.sum())} event(s) repeat an earlier one exactly (the same "
        f"{', '.join(subset)}), the first {_event_name(events, j)} repeating "
        f"{_event_name(events, i)}: a catalogue concatenated with itself? Clustering links "
        "each copy to its original at zero time and distance; drop the copies "
        "(DataFrame.drop_duplicates on those columns) and renumber event_id"
    )


def _plain(value):
    return value.item() if isinstance(value, np.generic) else value


def _event_name(events: pd.DataFrame, row: int) -> str:
    if "event_id" in events.columns:
        return f"event_id {_plain(events['event_id'].iloc[row])!r}"
    return f"row {row}"
