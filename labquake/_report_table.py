"""What every ``labquake report`` table is made of: its rows (a quantity, its unit, the
paper's value and where the paper gives it), the run values measured for them (numbers in
SI, text, or :class:`NotAvailable` with the reason), and the table and its text forms.

:mod:`labquake.report` measures the fault runs (the sawcut and shear scenes) against the
paper's Sections III-VII; :mod:`labquake.report_triaxial` the triaxial calibration runs
against its Section II.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


@dataclass(frozen=True)
class PaperValue:
    """One row of the report: a quantity the paper reports (or that states a run's scale).

    Attributes
    ----------
    key : str
        Name of the row (the ``key`` column of ``report.csv``).
    section : str
        Group of rows: scale, friction, events, largest event, interface, stress.
    quantity : str
        What the row is, in words.
    unit : str
        Display unit of the row (the run's value is converted to it from SI).
    paper : str
        The paper's value as it states it, or why it gives none.
    low, high : float or None
        The paper's value (or range over its six runs) in ``unit``; ``None`` where the
        paper gives no number.
    source : str
        Figure, table or section of the paper.
    """

    key: str
    section: str
    quantity: str
    unit: str
    paper: str
    low: float | None
    high: float | None
    source: str


# SI -> display unit of a row (units not listed: factor 1; the wear rate is in µm/m as
# labquake.stats.wear_rate returns it, and m per unit strain is numerically µm/µstrain)
_FACTOR = {"mm": 1e3, "µm": 1e6, "MPa": 1e-6, "GPa": 1e-9, "%": 100.0, "ms": 1e3, "µs": 1e6,
           "ns": 1e9, "mm/s": 1e3, "µm/µstrain/GPa": 1e9}  # fmt: skip
_INTEGER_KEYS = {"n_grains", "n_events", "n_families", "n_above_cs", "n_above_cp",
                 "n_large_events", "n_snapshots"}


@dataclass(frozen=True)
class NotAvailable:
    """A value the run files cannot give, with the reason."""

    reason: str

    def __str__(self) -> str:
        return f"not available: {self.reason}"


@dataclass
class Measurement:
    """One run measured: ``values`` (key -> SI float, text, or :class:`NotAvailable`) and
    the data its figures are drawn from; ``rows`` are the table's rows it was measured for
    (key -> :class:`PaperValue`)."""

    path: Path
    label: str
    values: dict
    events: object = None
    catalogue: str = ""
    data: dict = field(default_factory=dict)
    rows: dict = field(default_factory=dict)

    def display(self, key):
        """The value of row ``key`` in the row's display unit (or the text / NotAvailable)."""
        v = self.values.get(key, NotAvailable("not measured"))
        if isinstance(v, (NotAvailable, str)):
            return v
        return float(v) * _FACTOR.get(self.rows[key].unit, 1.0)


@dataclass
class Report:
    """What :func:`report` wrote."""

    out_dir: Path
    measurements: list
    table: object  # pandas.DataFrame, one row per quantity
    csv: Path
    markdown: Path
    figures: dict  # label -> {name: path or NotAvailable}
    figure_objects: dict  # label -> {name: Figure} (with keep_figures)
    seconds: dict
    envelope: object = None  # triaxial runs: their peaks' MohrCoulomb (or NotAvailable)


def _close(datasets) -> None:
    for ds in datasets:
        try:
            ds.close()
        except Exception:  # closing is best effort
            pass


def _config(attrs) -> dict:
    text = attrs.get("config")
    if not isinstance(text, str):
        return {}
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError:
        return {}


def _try(values, keys, compute):
    """Fill ``values[keys]`` from ``compute()`` (a tuple for several keys), or mark them
    not available with the reason ``compute`` raised."""
    keys = (keys,) if isinstance(keys, str) else tuple(keys)
    try:
        out = compute()
    except NotAvailableError as exc:
        out = (NotAvailable(str(exc)),) * len(keys)
    except (ValueError, KeyError, IndexError) as exc:
        out = (NotAvailable(f"{type(exc).__name__}: {exc}"),) * len(keys)
    if len(keys) == 1 and not isinstance(out, tuple):
        out = (out,)
    for key, value in zip(keys, out, strict=True):
        values[key] = value


class NotAvailableError(Exception):
    """Raised inside a measurement when the files lack what it needs (the message says what)."""


def _need(obj, reason):
    if obj is None or isinstance(obj, NotAvailable):
        raise NotAvailableError(reason if obj is None else obj.reason)
    return obj


def _open_group(path, group, data):
    from labquake.data_schema import SchemaError, open_run

    try:
        ds = open_run(path, group=group)
    except SchemaError as exc:
        if group is not None and "has no group" in str(exc):
            return NotAvailable(f"no {group} group")
        return NotAvailable(str(exc))
    data.setdefault("_open", []).append(ds)
    return ds


def _loading(history):
    """The history with a ``stage`` variable (1 everywhere when the file has none)."""
    if "stage" in history:
        return history
    return history.assign(stage=("time", np.ones(history.sizes["time"])))


def format_value(value, key=None) -> str:
    """A display value: 3 significant digits without exponent for moderate magnitudes."""
    if isinstance(value, (NotAvailable, str)):
        return str(value)
    v = float(value)
    if not math.isfinite(v):
        return "nan"
    if key in _INTEGER_KEYS:
        return f"{round(v):d}"
    if v == 0:
        return "0"
    mag = math.floor(math.log10(abs(v)))
    if -3 <= mag < 5:
        return f"{v:.{max(0, 2 - mag)}f}"
    return f"{v:.3g}"


def _table(measurements, rows):
    """The report's table: one row per :class:`PaperValue` of ``rows``, one column per
    measurement (in the row's display unit), the paper's value and its source."""
    import pandas as pd

    out = []
    for spec in rows:
        row = {"key": spec.key, "section": spec.section, "quantity": spec.quantity,
               "unit": spec.unit}  # fmt: skip
        for m in measurements:
            v = m.display(spec.key)
            row[m.label] = str(v) if isinstance(v, (NotAvailable, str)) else v
        row["paper"] = spec.paper
        row["source"] = spec.source
        out.append(row)
    return pd.DataFrame(out)


def format_table(table, labels) -> str:
    """The table as aligned plain text (what ``labquake report`` prints)."""
    head = ["quantity", "unit", *labels, "paper", "source"]
    body = [[r["quantity"], r["unit"], *(format_value(r[lab], r["key"]) for lab in labels),
             r["paper"], r["source"]] for _, r in table.iterrows()]  # fmt: skip
    widths = [max(len(str(c)) for c in col) for col in zip(head, *body, strict=True)]
    lines = ["  ".join(str(c).ljust(w) for c, w in zip(head, widths, strict=True))]
    lines.append("  ".join("-" * w for w in widths))
    section = None
    for (_, r), cells in zip(table.iterrows(), body, strict=True):
        if r["section"] != section:
            section = r["section"]
            lines.append(f"[{section}]")
        lines.append("  ".join(str(c).ljust(w) for c, w in zip(cells, widths, strict=True)))
    return "\n".join(line.rstrip() for line in lines)


def _markdown_table(table, labels) -> list:
    esc = str.maketrans({"|": "\\|"})
    lines = ["| quantity | unit | " + " | ".join(labels) + " | paper | source |",
             "|---|---|" + "---:|" * len(labels) + "---|---|"]  # fmt: skip
    section = None
    for _, r in table.iterrows():
        if r["section"] != section:
            section = r["section"]
            lines.append(f"| **{section}** |" + " |" * (len(labels) + 3))
        cells = [r["quantity"], r["unit"], *(format_value(r[lab], r["key"]) for lab in labels),
                 r["paper"], r["source"]]  # fmt: skip
        lines.append("| " + " | ".join(str(c).translate(esc) for c in cells) + " |")
    return lines


def _figure_lines(drawn, captions, out) -> list:
    """report.md's lines of one run's figures: each drawn one linked and shown under its
    caption (``captions``: name, caption), then those not drawn with the reason."""
    lines, missing = [], []
    for name, caption in captions:
        target = drawn.get(name)
        if isinstance(target, Path):
            rel = target.relative_to(out).as_posix()
            lines += ["", f"{caption}: [{rel}]({rel})", "", f"![{caption}]({rel})"]
        else:
            missing.append(f"* {name}: {target}")
    if missing:
        lines += ["", "Not drawn:", "", *missing]
    return lines
