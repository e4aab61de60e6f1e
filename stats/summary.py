"""The headline numbers of one catalogue, computed one way for ``labquake run``, ``report``
and ``sweep``.

The b-value of a catalogue: magnitudes binned at :data:`DELTA_M`, the completeness
magnitude by maximum curvature (:func:`~labquake.stats.mc_maxc`, +0.2), the classic
(Tinti–Mulargia) estimate above it, and NaN with the reason when fewer than
:data:`MIN_EVENTS_B` events are catalogued or complete: a b-value from a handful of
events is noise (its standard error ≈ b/√n is 0.3 at n = 10).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .completeness import mc_maxc
from .gutenberg_richter import MIN_EVENTS_B, b_value, bin_magnitudes

__all__ = ["DELTA_M", "MIN_EVENTS_B", "CatalogueBValue", "catalogue_b_value"]

DELTA_M = 0.1  # magnitude bin of the b-value and the frequency–magnitude figure
# MIN_EVENTS_B (10): fewer events (in all, or at or above Mc): no b-value


@dataclass(frozen=True)
class CatalogueBValue:
    """``b`` ± ``std`` above ``mc`` from ``n`` events; NaN with ``reason`` when not computed."""

    b: float
    std: float
    mc: float
    n: int
    reason: str = ""


def catalogue_b_value(magnitudes, delta_m: float = DELTA_M,
                      min_events: int = MIN_EVENTS_B) -> CatalogueBValue:  # fmt: skip
    """The catalogue's b-value by the rule of the module docstring."""
    m = np.asarray(magnitudes, float)
    m = m[np.isfinite(m)]
    if m.size < min_events:
        why = f"{m.size} events; a b-value needs at least {min_events}"
        return CatalogueBValue(math.nan, math.nan, math.nan, int(m.size), why)
    binned = bin_magnitudes(m, delta_m)
    mc = float(mc_maxc(binned, delta_m))
    n_above = int(np.sum(binned >= mc - delta_m / 2 - 1e-9))
    if n_above < min_events:
        return CatalogueBValue(math.nan, math.nan, mc, n_above,
                               f"{n_above} events at or above Mc {mc:.2f}; a b-value needs "
                               f"at least {min_events}")  # fmt: skip
    try:
        fit = b_value(binned, mc, delta_m)
    except ValueError as exc:  # e.g. every complete event in the lowest bin: no slope
        return CatalogueBValue(math.nan, math.nan, mc, n_above, f"no b-value: {exc}")
    return CatalogueBValue(float(fit.b), float(fit.std), mc, int(fit.n))
