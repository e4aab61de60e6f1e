"""The table of scene kinds that have an experiment, filled by the run classes themselves.

A run class registers its kind where it is defined::

    @register_run("twoblock", fault=True)
    class TwoBlockRun: ...

and the package (``labquake.solver.experiments``) imports every experiment module, so the
table is complete once the package is imported.  ``RUNS`` (kind -> run class) and
``FAULT_KINDS`` (the kinds whose runs have a fault, driven by
``labquake.solver.drivers.fault``; the others go to the triaxial driver) are read-only
views of the one table, in registration order: a kind registered later, or removed, shows
in both at once.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

__all__ = ["FAULT_KINDS", "RUNS", "register_run"]


@dataclass(frozen=True)
class RegisteredRun:
    """One row of the table: a scene kind, its run class, whether the run has a fault."""

    kind: str
    run: type
    fault: bool


# kind -> its row; written only by register_run
_TABLE: dict[str, RegisteredRun] = {}


def register_run(kind: str, *, fault: bool = False):
    """Class decorator: the run class of the scene kind ``kind``.

    Parameters
    ----------
    kind : str
        The scene kind (the ``kind`` key of its scenes).
    fault : bool
        The run has a fault and is driven by the fault runner; otherwise by the triaxial
        driver.

    Raises
    ------
    ValueError
        ``kind`` is already registered (the message names it and both classes), or is not
        a non-empty string.
    """
    if not isinstance(kind, str) or not kind:
        raise ValueError(f"scene kind {kind!r}: expected a non-empty string")

    def decorate(cls: type) -> type:
        if kind in _TABLE:
            raise ValueError(
                f"scene kind {kind!r} is registered twice: by {_name(_TABLE[kind].run)} and "
                f"by {_name(cls)}"
            )
        _TABLE[kind] = RegisteredRun(kind, cls, bool(fault))
        return cls

    return decorate


def _name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


class _Runs(Mapping):
    """kind -> run class, every registered kind."""

    def __getitem__(self, kind: str) -> type:
        return _TABLE[kind].run

    def __iter__(self):
        return iter(_TABLE)

    def __len__(self) -> int:
        return len(_TABLE)

    def __repr__(self) -> str:
        return repr({kind: row.run for kind, row in _TABLE.items()})


class _FaultKinds(Sequence):
    """The registered kinds whose runs have a fault; equal to the tuple of them (it is a
    view, so not hashable)."""

    def _kinds(self) -> tuple[str, ...]:
        return tuple(kind for kind, row in _TABLE.items() if row.fault)

    def __getitem__(self, index):
        return self._kinds()[index]

    def __len__(self) -> int:
        return len(self._kinds())

    def __contains__(self, kind) -> bool:
        row = _TABLE.get(kind) if isinstance(kind, str) else None
        return row is not None and row.fault

    def __eq__(self, other) -> bool:
        if isinstance(other, _FaultKinds):
            other = other._kinds()
        return self._kinds() == other

    def __repr__(self) -> str:
        return repr(self._kinds())


RUNS: Mapping[str, type] = _Runs()
FAULT_KINDS: Sequence[str] = _FaultKinds()
