"""Units a catalogue file may declare for its columns, and their conversion to the schema's.

A catalogue holds SI values (:data:`~labquake.data_schema.EVENT_COLUMNS`).  A file may
declare other units in its ``attrs["units"]`` (the CSV ``# attrs:`` header line, the
Parquet ``labquake`` metadata): :func:`to_schema_unit` says by what exact factor a declared
unit of a column's quantity converts to the schema's unit, and refuses a unit it does not
know or one of another quantity.  The table is small and explicit: the quantities of the
schema's columns and the units a laboratory catalogue is written in.

Spellings: a product may be written with a space, ``·``, ``*``, ``.`` or ``-`` (``N·m``,
``dyn*cm``, ``dyne-cm``), micro as ``u``, ``µ`` or ``μ``, a rate as ``/s`` or ``s-1``
(``m s-1``).
"""

from __future__ import annotations

import re
from fractions import Fraction

from .errors import SchemaError

__all__ = ["QUANTITIES", "convert", "normalise_unit", "to_schema_unit"]

# quantity: (schema unit, {unit: its value in the schema unit, exact})
QUANTITIES: dict[str, tuple[str, dict[str, Fraction]]] = {
    "time": ("s", {"s": Fraction(1), "ms": Fraction(1, 10**3), "us": Fraction(1, 10**6),
                   "ns": Fraction(1, 10**9)}),
    "length": ("m", {"m": Fraction(1), "mm": Fraction(1, 10**3), "um": Fraction(1, 10**6),
                     "km": Fraction(10**3)}),
    "velocity": ("m/s", {"m/s": Fraction(1), "mm/s": Fraction(1, 10**3),
                         "um/s": Fraction(1, 10**6), "km/s": Fraction(10**3)}),
    "moment": ("N m", {"N m": Fraction(1), "dyn cm": Fraction(1, 10**7)}),
    "stress": ("Pa", {"Pa": Fraction(1), "kPa": Fraction(10**3), "MPa": Fraction(10**6),
                      "GPa": Fraction(10**9), "bar": Fraction(10**5)}),
    "energy": ("J", {"J": Fraction(1), "mJ": Fraction(1, 10**3), "uJ": Fraction(1, 10**6),
                     "erg": Fraction(1, 10**7)}),
}  # fmt: skip
_BY_SCHEMA_UNIT = {unit: name for name, (unit, _) in QUANTITIES.items()}
# other spellings of the table's units (after the separators are made spaces)
_SPELLINGS = {"Nm": "N m", "dyne cm": "dyn cm", "dyn cm": "dyn cm", "sec": "s"}
# declared units a dimensionless or text column may carry
_NO_UNIT = {"1", "", "-", "none", "dimensionless"}


def normalise_unit(unit: str) -> str:
    """``unit`` in the table's spelling (``dyne-cm`` -> ``dyn cm``, ``µs`` -> ``us``)."""
    u = " ".join(str(unit).replace("µ", "u").replace("μ", "u").split())
    # a product written with a separator between two unit symbols: a space
    u = re.sub(r"(?<=[A-Za-z])\s*[·⋅*.\-]\s*(?=[A-Za-z])", " ", u)
    u = re.sub(r"^(\w+) s\^?-1$", r"\1/s", u)  # m s-1, m s^-1 -> m/s
    return _SPELLINGS.get(u, u)


def _quantity_of(unit: str) -> str | None:
    for name, (_, table) in QUANTITIES.items():
        if unit in table:
            return name
    return None


def to_schema_unit(column: str, declared, schema_unit: str) -> Fraction:
    """The exact factor that turns values of ``column`` in the ``declared`` unit into
    ``schema_unit`` (1 when they are the same unit, however spelt).

    Raises
    ------
    SchemaError
        A unit the table does not know, one of another quantity (``t_hypo`` in ``m``), or
        any unit other than the schema's on a column the table has no quantity for
        (dimensionless, integer and text columns).
    """
    found = normalise_unit(declared)
    quantity = _BY_SCHEMA_UNIT.get(schema_unit)
    if quantity is None:  # dimensionless, text, ns of an integer time, degrees
        same = found == schema_unit or (schema_unit in _NO_UNIT and found.lower() in _NO_UNIT)
        if not same:
            raise SchemaError(
                f"column {column!r} is declared in {declared!r}; expected {schema_unit!r} "
                "(no other unit is converted for it)"
            )
        return Fraction(1)
    table = QUANTITIES[quantity][1]
    if found in table:
        return table[found]
    other = _quantity_of(found)
    known = ", ".join(table)
    if other is not None:
        raise SchemaError(
            f"column {column!r} is declared in {declared!r}, a unit of {other}; expected a "
            f"unit of {quantity} ({known})"
        )
    raise SchemaError(
        f"column {column!r} is declared in the unknown unit {declared!r}; expected a unit of "
        f"{quantity} ({known})"
    )


def convert(values, factor: Fraction):
    """``values`` (a float array or Series) times the exact ``factor``, rounded once where
    the factor is an integer or its inverse (1 ms is exactly 1e-3 s, 1 dyn cm 1e-7 N m)."""
    if factor == 1:
        return values
    if factor.denominator == 1:
        return values * float(factor.numerator)
    if factor.numerator == 1:
        return values / float(factor.denominator)
    return values * float(factor.numerator) / float(factor.denominator)
