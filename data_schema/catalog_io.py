"""Catalogue files: CSV and Parquet with units and attributes kept.

CSV layout: comment lines first, then an ordinary CSV table that any tool reads::

    # labquake catalogue, schema_version 1
    # attrs: {"units": {"t_start": "s", ...}, "threshold": 0.1, ...}
    event_id,t_start,...

Floats are written with the shortest repr that round-trips, so a read gives back the exact
values.  Parquet keeps the same JSON under the file's key-value metadata ``labquake``.
"""

from __future__ import annotations

import copy
import io
import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from labquake._paths import refuse_hdf5, replacing

from .catalog import (
    EVENT_COLUMNS,
    EXTRA_EVENT_COLUMNS,
    FAMILY_COLUMNS,
    QUAKEML_COLUMNS,
    check_rows,
    column_units,
    duplicate_events,
)
from .errors import SchemaError
from .units import convert, to_schema_unit

_MAGIC = "# labquake catalogue, schema_version "
# the catalogue schema this labquake reads and writes
SCHEMA_VERSION = "1"
_KINDS = {
    c.name: c.kind for c in EVENT_COLUMNS + EXTRA_EVENT_COLUMNS + FAMILY_COLUMNS + QUAKEML_COLUMNS
}
# text columns (the QuakeML fields, truncated_by) are read as text even when they look
# like numbers
_TEXTS = {c.name: "str" for c in EXTRA_EVENT_COLUMNS + QUAKEML_COLUMNS if c.kind == "O"}


def jsonable(value):
    """``value`` (attrs: dicts, lists, numpy scalars and arrays) as plain JSON-able Python."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return [jsonable(v) for v in value.tolist()]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, str | int | float | bool) or value is None:
        return value
    return str(value)


def _attrs_for(events: pd.DataFrame) -> dict:
    attrs = jsonable(dict(events.attrs))
    units = dict(column_units(events.columns))
    units.update(attrs.get("units", {}) or {})
    attrs["units"] = {k: v for k, v in units.items() if k in events.columns}
    if "schema_version" in attrs:  # (the catalogue's, whatever the table had: a run's)
        attrs["schema_version"] = SCHEMA_VERSION
    return attrs


# the CSV header's record of the dtypes of columns the schema does not know (read back so)
_CSV_DTYPES = "csv_dtypes"
# pandas' missing-value spellings, which a number column keeps
_DEFAULT_NA = ["", "#N/A", "#N/A N/A", "#NA", "-1.#IND", "-1.#QNAN", "-NaN", "-nan", "1.#IND",
               "1.#QNAN", "<NA>", "N/A", "NA", "NULL", "NaN", "None", "n/a", "nan", "null"]


def _extra_dtypes(events: pd.DataFrame) -> dict:
    """The dtypes of the columns the schema does not know, that CSV would not give back:
    text (``"str"``), and numbers narrower than float64 and int64."""
    out = {}
    for name in events.columns:
        if name in _KINDS:
            continue
        dt = events[name].dtype
        if dt.kind == "O" or pd.api.types.is_string_dtype(dt):
            if events[name].map(lambda v: isinstance(v, str) or v is None or v != v).all():
                out[str(name)] = "str"
        elif dt.kind in "iuf" and dt not in (np.float64, np.int64):
            out[str(name)] = str(dt)
    return out


def _na_values(header: str | None, texts: list) -> dict:
    """Per column, what a CSV field reads as missing: pandas' defaults, but only the empty
    field for text."""
    if header is None:
        return {}
    columns = pd.read_csv(io.StringIO(header), nrows=0).columns  # (named as pandas reads them)
    return {c: ([""] if c in texts else _DEFAULT_NA) for c in columns}


def _format(path: Path, fmt: str | None) -> str:
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt in ("pq", "parq"):
        fmt = "parquet"
    if fmt not in ("csv", "parquet"):
        raise ValueError(
            f"catalogue format {fmt!r} (from {str(path)!r}) is not supported; "
            "expected 'csv' or 'parquet' (use labquake.catalog.write_quakeml for QuakeML)"
        )
    return fmt


def write_catalog(events: pd.DataFrame, path, format: str | None = None, *,
                  overwrite: bool = True) -> Path:  # fmt: skip
    """Write a catalogue table to CSV or Parquet, keeping units and attributes.

    Parameters
    ----------
    events : pandas.DataFrame
        Catalogue (from :func:`labquake.catalog.detect_events` or later stages).
    path : str or os.PathLike
        Destination; the format follows the suffix (``.csv``, ``.parquet``) unless given.
    format : {"csv", "parquet"}, optional
    overwrite : bool
        Replace a file at ``path`` (default).  False: never (``FileExistsError``), not even
        one that another writer put there while this one wrote; the new file is then kept
        beside it, named in the error.

    Returns
    -------
    pathlib.Path
    """
    path = Path(path)
    fmt = _format(path, format)
    with warnings.catch_warnings():  # (checked in the schema's units, converted quietly)
        warnings.simplefilter("ignore", UserWarning)
        check_rows(in_schema_units(events, "write_catalog"), where="write_catalog: ")
    attrs = _attrs_for(events)
    if not overwrite and path.exists():
        raise FileExistsError(f"{str(path)!r} exists; pass overwrite=True to replace it")
    refuse_hdf5(path, "write_catalog")
    # (a name of its own: two writers never share one)
    with replacing(path, exclusive=not overwrite) as partial:
        if fmt == "csv":
            header = dict(attrs)
            dtypes = _extra_dtypes(events)
            if dtypes:
                header[_CSV_DTYPES] = dtypes
            with open(partial, "w", newline="", encoding="utf-8") as fh:
                fh.write(f"{_MAGIC}{SCHEMA_VERSION}\n")
                fh.write("# attrs: " + json.dumps(header, sort_keys=True) + "\n")
                events.to_csv(fh, index=False, lineterminator="\n")
        else:
            pa, pq = _pyarrow()
            table = pa.Table.from_pandas(events, preserve_index=False)
            meta = dict(table.schema.metadata or {})
            meta[b"labquake"] = json.dumps(attrs, sort_keys=True).encode()
            pq.write_table(table.replace_schema_metadata(meta), partial)
    return path


def read_catalog(path, format: str | None = None) -> pd.DataFrame:
    """Read a catalogue written by :func:`write_catalog` (CSV or Parquet).

    Known columns get their schema dtypes back (int64, float64, bool, str); units and the
    other attributes are restored in ``events.attrs``.  A column the file declares in
    another unit of its quantity (``attrs["units"]``: ``ms``, ``dyn cm``, ``MPa``...;
    ``labquake.data_schema.units``) is converted to the schema's SI unit, recorded in
    ``attrs["units_converted"]`` and warned about.

    Raises
    ------
    SchemaError
        A declared unit that is unknown or of another quantity (``t_hypo`` in ``m``), a
        duplicated ``event_id``, an event whose ``t_end`` precedes its ``t_start``; each
        naming the column or event, the value and what was expected.  Rows that repeat an
        earlier event exactly under another id are warned about (``UserWarning``).
    """
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"catalogue file {str(path)!r} does not exist")
    fmt = _format(path, format)
    if fmt == "csv":
        attrs, skip = {}, 0
        with open(path, encoding="utf-8") as fh:
            header = None
            for line in fh:
                if not line.startswith("#"):
                    header = line
                    break
                skip += 1
                if line.startswith(_MAGIC):
                    _check_version(line[len(_MAGIC) :].strip(), path.name, "its first line")
                if line.startswith("# attrs: "):
                    try:
                        attrs = json.loads(line[len("# attrs: ") :])
                    except json.JSONDecodeError as exc:
                        raise SchemaError(
                            f"{path.name}: the '# attrs:' header line is not valid JSON ({exc})"
                        ) from None
            if header is not None:
                _refuse_joined(fh.read(), header, skip + 2, path.name)
        # pandas >= 3 parses floats round-trip by default (and deprecates the option)
        exact = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
        extra = attrs.pop(_CSV_DTYPES, None) or {}
        if not isinstance(extra, dict):
            raise SchemaError(f"{path.name}: attrs[{_CSV_DTYPES!r}] is {extra!r}; expected a "
                              "mapping column -> dtype")  # fmt: skip
        dtype = {**_TEXTS, **{c: ("str" if d == "str" else d) for c, d in extra.items()}}
        # a text column keeps its "NA", "null" or "nan": only an empty field is missing
        texts = [c for c, d in dtype.items() if d == "str"]
        events = pd.read_csv(path, skiprows=skip, dtype=dtype, keep_default_na=False,
                             na_values=_na_values(header, texts), **exact)  # fmt: skip
    else:
        _, pq = _pyarrow()
        table = pq.read_table(path)
        raw = (table.schema.metadata or {}).get(b"labquake")
        attrs = json.loads(raw) if raw else {}
        events = table.to_pandas()
    first_line = skip + 2 if fmt == "csv" else None
    for name in events.columns:
        kind = _KINDS.get(name)
        if kind == "i" and events[name].dtype.kind != "i":
            events[name] = _integers(events[name], path.name, first_line)
        elif kind == "b" and events[name].dtype.kind != "b":
            values = events[name].astype(str).str.lower()
            ok = values.isin(["true", "false"]).to_numpy()
            if not ok.all():
                raise SchemaError(_where(path.name, name, events[name], ok, first_line)
                                  + "; expected True or False")  # fmt: skip
            events[name] = values == "true"
        elif kind == "f":
            events[name] = _numbers(events[name], path.name, first_line)
    if "schema_version" in attrs:
        _check_version(str(attrs["schema_version"]), path.name, "attrs['schema_version']")
    events.attrs.update(attrs)
    declared = attrs.get("units", {}) or {}
    if not isinstance(declared, dict):
        raise SchemaError(f"{path.name}: attrs['units'] is {declared!r}; expected a mapping "
                          "column -> unit")  # fmt: skip
    events.attrs["units"] = {**column_units(events.columns), **declared}
    _to_schema_units(events, declared, path.name)
    check_rows(events, where=f"{path.name}: ")
    message = duplicate_events(events)
    if message is not None:
        warnings.warn(f"read_catalog: {path.name}: {message}", UserWarning, stacklevel=2)
    return events


def _check_version(found: str, file: str, where: str) -> None:
    if found != SCHEMA_VERSION:
        raise SchemaError(f"{file}: {where} gives catalogue schema_version {found!r}; this "
                          f"labquake reads schema_version {SCHEMA_VERSION!r} (a newer "
                          "labquake's catalogue? upgrade labquake)")  # fmt: skip


def _where(file: str, name: str, column: pd.Series, ok: np.ndarray, first_line) -> str:
    """``FILE: column NAME, row I (line L): VALUE`` of the first row that is not ``ok``."""
    i = int(np.flatnonzero(~ok)[0])
    line = "" if first_line is None else f" (line {first_line + i})"
    value = column.iloc[i]
    value = "a missing value" if pd.isna(value) else repr(getattr(value, "item", lambda: value)())
    return f"{file}: column {name!r}, row {i}{line}: {value}"


def _numbers(column: pd.Series, file: str, first_line) -> pd.Series:
    """A float column as float64; a field that is not a number is an error naming it."""
    if column.dtype.kind in "fiub":
        return column.astype(np.float64)
    values = pd.to_numeric(column, errors="coerce")
    ok = (values.notna() | column.isna()).to_numpy()
    if not ok.all():
        raise SchemaError(_where(file, str(column.name), column, ok, first_line)
                          + "; expected a number")  # fmt: skip
    return values.astype(np.float64)


def _integers(column: pd.Series, file: str, first_line) -> pd.Series:
    """An integer column as int64.  A missing field, a fraction (a count of 3.7 stations)
    or a float at or above 2**53 (an ``origin_time_ns`` written in float notation has lost
    its last digits) is an error naming the row and the value: none is rounded away."""
    name = str(column.name)
    if column.dtype.kind == "O":  # (text that parses as integers stays exact)
        parsed = pd.to_numeric(column, errors="coerce")
        if parsed.dtype.kind in "iu":
            return parsed.astype(np.int64)
    values = _numbers(column, file, first_line).to_numpy()
    finite = np.isfinite(values)
    if not finite.all():
        raise SchemaError(_where(file, name, column, finite, first_line)
                          + "; expected an integer")
    whole = values == np.round(values)
    if not whole.all():
        raise SchemaError(_where(file, name, column, whole, first_line)
                          + "; expected an integer")  # fmt: skip
    exact = np.abs(values) < 2.0**53
    if not exact.all():
        raise SchemaError(_where(file, name, column, exact, first_line)
                          + "; expected an integer written as one: a float this large "
                          "(2**53 or more) has lost its last digits")  # fmt: skip
    return pd.Series(values.astype(np.int64), index=column.index, name=column.name)


def _refuse_joined(body: str, header: str, first: int, name: str) -> None:
    """Refuse a CSV catalogue whose ``body`` (the text after its column header row
    ``header``, from line number ``first`` on) holds a second header, as two catalogues
    joined by ``cat a.csv b.csv`` do: a labquake header line (``# labquake catalogue``,
    ``# attrs:``) or the column header row again.  Without this, pandas fails on the JSON
    line with a tokenizer message, or reads the header row as an event."""
    text = "\n" + body + ("" if body.endswith("\n") else "\n")
    row = header if header.endswith("\n") else header + "\n"
    found = []
    for mark, what in ((f"\n{_MAGIC.rstrip()}", "a second labquake header line"),
                       ("\n# attrs:", "a second '# attrs:' header line"),
                       ("\n" + row, "the column header row again")):  # fmt: skip
        at = text.find(mark)
        if at >= 0:
            found.append((at, what))
    if not found:
        return
    at, what = min(found)
    number = first + text.count("\n", 0, at + 1) - 1
    raise SchemaError(
        f"{name}: line {number} is {what}: the file looks like two catalogues joined (cat "
        "a.csv b.csv); read each with read_catalog, join them with pandas.concat and "
        "renumber event_id 0..N-1, or cut the file before that line"
    )


def in_schema_units(events: pd.DataFrame, who: str) -> pd.DataFrame:
    """``events`` with every schema column in the schema's unit, for a function ``who``
    that computes with them: the table itself when its ``attrs["units"]`` declares no
    other unit for them, else a converted copy (``attrs["units_converted"]`` records each
    column, one ``UserWarning`` says so), as :func:`read_catalog` converts a file.

    Raises
    ------
    SchemaError
        A declared unit that is unknown or of another quantity (``t_hypo`` in ``m``),
        naming ``who``, the column and the unit; nothing is converted then.
    """
    if not isinstance(events, pd.DataFrame):
        return events  # (the caller's own type check names it)
    declared = events.attrs.get("units") or {}
    if not isinstance(declared, dict):
        raise SchemaError(f"{who}: attrs['units'] is {declared!r}; expected a mapping column "
                          "-> unit")  # fmt: skip
    schema = column_units(events.columns)
    if all(declared.get(c, unit) == unit for c, unit in schema.items()):
        return events
    out = events.copy()
    out.attrs = copy.deepcopy(events.attrs)
    _to_schema_units(out, dict(declared), who, who=who)
    return out


def _to_schema_units(events: pd.DataFrame, declared: dict, name: str,
                     who: str = "read_catalog") -> None:  # fmt: skip
    """Convert the columns the file declares in other units than the schema's (a unit of
    the column's quantity, ``labquake.data_schema.units``) to the schema's, in place;
    record each in ``attrs["units_converted"]`` and say so in one warning.  A unit that is
    unknown or of another quantity is refused before anything is converted."""
    schema = column_units(events.columns)
    factors = {}
    for column, unit in declared.items():
        if column not in schema or unit == schema[column]:
            continue
        try:
            factor = to_schema_unit(column, unit, schema[column])
        except SchemaError as exc:
            raise SchemaError(f"{name}: {exc}") from None
        factors[column] = (unit, factor)
    said = []
    for column, (unit, factor) in factors.items():
        events[column] = convert(events[column], factor)
        events.attrs["units"][column] = schema[column]
        if factor != 1:
            events.attrs.setdefault("units_converted", {})[column] = f"{unit} -> {schema[column]}"
            said.append(f"{column!r} from {unit!r} to {schema[column]!r} (x {float(factor):g})")
    if said:
        where = f"{who}: {name}" if who == "read_catalog" else who
        what = "the file" if who == "read_catalog" else "its attrs['units']"
        warnings.warn(f"{where}: converted {', '.join(said)}, as {what} declares", UserWarning,
                      stacklevel=3 if who == "read_catalog" else 4)  # fmt: skip


def _pyarrow():
    """pyarrow and pyarrow.parquet, or an error that says how to get them."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            "Parquet catalogues need pyarrow: pip install 'labquake[parquet]' (or pyarrow); "
            "CSV needs nothing more"
        ) from None
    return pa, pq
