"""Synthetic catalogues with known families, for testing and calibrating clustering.

Background mainshocks are a Poisson process in time, uniform along a fault of length L,
with Gutenberg–Richter magnitudes truncated to ``[m_min, m_max]``.  Each mainshock of
magnitude m has a Poisson number of aftershocks of mean :math:`K 10^{\\alpha (m - m_{min})}`
at Omori–Utsu times,

.. math::

    p(\\tau) \\propto (\\tau + c)^{-p}, \\qquad 0 \\le \\tau \\le \\tau_{max},

and, with probability ``foreshock_probability``, ``1 + Poisson(foreshock_mean - 1)``
foreshocks at the same law mirrored before it (inverse Omori).  Members are smaller than
their mainshock (GR truncated below m) and sit around the mainshock's rupture centre with
a Gaussian spread of ``spread`` rupture lengths, reflected into the fault.  Events outside
``[0, duration]`` are dropped, as a finite record would.

Rupture sizes follow a 2-D crack: :math:`M_0 = W \\Delta\\sigma \\ell^2`, slip
:math:`\\bar D = M_0 / (G W \\ell)`; magnitude :math:`M_w = \\tfrac23(\\log_{10} M_0 - 9.1)`
(docs/physics.md "Events").  The other catalogue columns are filled consistently with this
scaling so that :func:`labquake.data_schema.validate_catalog` passes; they are order-of-
magnitude values, not a rupture simulation (use :mod:`labquake.catalog.synthetic` for run
files).

:func:`etas_sequence` is an epidemic-type aftershock sequence (ETAS; Ogata 1988, J. Am.
Stat. Assoc. 83, 9–27) on the same fault: every event, background or triggered, has
offspring, and the truth is each event's direct parent.  :func:`etas_sequence_map` is the
same process on the map (latitude, longitude, depth in a rectangle such as
:data:`SWISS_RECTANGLE`), with an isotropic 2-D power-law triggering kernel.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from labquake.data_schema import (
    EVENT_COLUMNS,
    EXTRA_EVENT_COLUMNS,
    column_units,
)

__all__ = [
    "ETAS_MAP_SETS",
    "ETAS_SETS",
    "SWISS_RECTANGLE",
    "assignment_accuracy",
    "best_triggered_f1",
    "etas_sequence",
    "etas_sequence_map",
    "family_sequence",
    "triggered_f1",
]


def _gr(rng, n, b, lo, hi):
    """Gutenberg–Richter magnitudes truncated to [lo, hi) (hi may vary per draw)."""
    beta = b * np.log(10.0)
    u = rng.random(n)
    span = 1.0 - np.exp(-beta * (np.asarray(hi) - lo))
    return lo - np.log1p(-u * span) / beta


def _omori(rng, n, c, p, tau_max):
    u = rng.random(n)
    if abs(p - 1.0) < 1e-12:
        return c * np.expm1(u * np.log1p(tau_max / c))
    a = c ** (1.0 - p)
    z = (c + tau_max) ** (1.0 - p)
    return (a - u * (a - z)) ** (1.0 / (1.0 - p)) - c


def _reflect(x, length):
    period = 2.0 * length
    x = np.mod(x, period)
    return np.where(x > length, period - x, x)


def _rupture_length(m, width, stress_drop):
    """Crack length [m] of magnitude ``m``: M0 = W Δσ ℓ² with M0 = 10^(1.5 m + 9.1)."""
    moment = 10.0 ** (1.5 * np.asarray(m, dtype=np.float64) + 9.1)
    return np.sqrt(moment / (width * stress_drop))


def _catalogue(
    t,
    x,
    m,
    u,
    *,
    fault_length,
    station_spacing,
    stress_drop,
    shear_modulus,
    width,
    rupture_velocity,
    caller,
):
    """Catalogue columns of events at times ``t`` [s], hypocentres ``x`` [m], magnitudes
    ``m``; ``u`` in [0, 1) places each hypocentre along its rupture.

    Returns the table in time order (``event_id`` 0..n-1) and the order applied to the
    inputs (so that truth arrays can follow).
    """
    ell = _rupture_length(m, width, stress_drop)
    x_min = x - u * ell
    x_max = x_min + ell
    cut_first, cut_last = x_min < 0.0, x_max > fault_length
    truncated = cut_first | cut_last
    x_min = np.clip(x_min, 0.0, fault_length)
    x_max = np.clip(x_max, 0.0, fault_length)
    if station_spacing is not None:
        if not station_spacing > 0:
            raise ValueError(f"{caller}: station_spacing={station_spacing!r}; expected > 0")
        snap = float(station_spacing)
        x = np.round(x / snap) * snap
        x_min = np.minimum(np.floor(x_min / snap) * snap, x)
        x_max = np.maximum(np.ceil(x_max / snap) * snap, x)
    x_min = np.minimum(x_min, x)
    x_max = np.maximum(x_max, x)

    order = np.lexsort((np.arange(t.size), t))
    t, x, m = t[order], x[order], m[order]
    x_min, x_max, truncated, ell = x_min[order], x_max[order], truncated[order], ell[order]
    cut_first, cut_last = cut_first[order], cut_last[order]
    n = t.size

    moment = 10.0 ** (1.5 * m + 9.1)
    magnitude = (2.0 / 3.0) * (np.log10(moment) - 9.1)
    dur = ell / rupture_velocity
    t_end = t + dur
    slip_mean = moment / (shear_modulus * width * ell)
    spacing = station_spacing if station_spacing is not None else ell / 10.0
    n_stations = np.maximum(1, np.round((x_max - x_min) / spacing).astype(np.int64) + 1)
    radiated = 0.5 * stress_drop / shear_modulus * moment * 0.5
    fracture = 0.25 * stress_drop * slip_mean * ell * width
    cols = {
        "event_id": np.arange(n, dtype=np.int64),
        "t_start": t,
        "t_end": t_end,
        "duration": t_end - t,
        "t_hypo": t.copy(),
        "x_hypo": x,
        "x_min": x_min,
        "x_max": x_max,
        "extent": x_max - x_min,
        "slip_mean": slip_mean,
        "slip_max": 1.5 * slip_mean,
        "peak_slip_rate": 3.0 * slip_mean / dur,
        "moment": moment,
        "magnitude": magnitude,
        "stress_drop": np.full(n, float(stress_drop)),
        "stress_drop_energy": np.full(n, 1.1 * float(stress_drop)),
        "energy_radiated": radiated,
        "energy_fracture": fracture,
        "energy_dissipated": radiated + fracture + 2.0 * fracture,
        "rupture_velocity": np.full(n, float(rupture_velocity)),
        "truncated": truncated,
        "energy_heat": 2.0 * fracture,
        "n_stations": n_stations,
        "n_samples": n_stations * 8,
        "gap": np.zeros(n, bool),
        "rupture_velocity_unresolved": np.zeros(n, bool),
        "rupture_velocity_min": np.full(n, 0.9 * float(rupture_velocity)),
        "rupture_velocity_max": np.full(n, 1.1 * float(rupture_velocity)),
        "truncated_by": np.array([", ".join(name for cut, name in ((a, "first station"),
                                                                  (b, "last station")) if cut)
                                  or "none" for a, b in zip(cut_first, cut_last, strict=True)],
                                 dtype=object),
    }
    events = pd.DataFrame(cols)
    assert list(events.columns) == [c.name for c in EVENT_COLUMNS + EXTRA_EVENT_COLUMNS]
    return events, order


def family_sequence(
    n_background: int = 150,
    *,
    duration: float = 1.0,
    fault_length: float = 0.016,
    m_min: float = -8.5,
    m_max: float = -7.0,
    b: float = 1.0,
    productivity: float = 1.0,
    alpha: float = 1.0,
    omori_c: float = 1e-6,
    omori_p: float = 1.2,
    tau_max: float = 2e-3,
    foreshock_probability: float = 0.2,
    foreshock_mean: float = 1.5,
    spread: float = 0.5,
    stress_drop: float = 1e6,
    shear_modulus: float = 27.1e9,
    width: float = 0.01,
    rupture_velocity: float = 2000.0,
    station_spacing: float | None = None,
    seed=0,
) -> pd.DataFrame:
    """A catalogue of mainshock–aftershock–foreshock families on Poisson background.

    Parameters
    ----------
    n_background : int
        Expected number of background (mainshock or isolated) events.
    duration : float
        Record length [s].
    fault_length : float
        Fault length L [m].
    m_min, m_max, b : float
        Magnitude range and b-value of the Gutenberg–Richter law.
    productivity, alpha : float
        K and α of the aftershock productivity :math:`K 10^{\\alpha (m - m_{min})}`.
    omori_c, omori_p, tau_max : float
        Omori–Utsu c [s], p and the longest delay [s] of aftershocks and foreshocks.
    foreshock_probability, foreshock_mean : float
        Chance that a mainshock has foreshocks, and their mean number when it does (≥ 1).
    spread : float
        Standard deviation of member positions around the rupture centre, in rupture
        lengths of the mainshock.
    stress_drop, shear_modulus, width, rupture_velocity : float
        Δσ [Pa], G [Pa], out-of-plane width W [m] and rupture speed [m/s] of the size
        scaling.
    station_spacing : float, optional
        Snap hypocentres and rupture ends to stations this far apart [m] (as a detected
        catalogue would); default: continuous positions.
    seed : int or numpy.random.Generator

    Returns
    -------
    pandas.DataFrame
        Catalogue columns (``EVENT_COLUMNS`` and ``EXTRA_EVENT_COLUMNS``) ordered by
        ``t_start`` with ``attrs["units"]``, plus the truth: ``family_id`` (one per
        background event, numbered in time), ``role`` and ``parent_id`` (the family's
        mainshock for foreshocks and aftershocks, -1 otherwise).
    """
    rng = np.random.default_rng(seed)
    if foreshock_mean < 1.0:
        raise ValueError(f"family_sequence: foreshock_mean={foreshock_mean!r}; expected >= 1")
    for name, v in (
        ("duration", duration),
        ("fault_length", fault_length),
        ("omori_c", omori_c),
        ("tau_max", tau_max),
        ("stress_drop", stress_drop),
        ("width", width),
    ):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"family_sequence: {name}={v!r}; expected a finite value > 0")
    if not m_max > m_min:
        raise ValueError(f"family_sequence: m_max={m_max!r} must exceed m_min={m_min!r}")
    n_bg = int(rng.poisson(n_background))
    t_bg = np.sort(rng.uniform(0.0, duration, n_bg))
    x_bg = rng.uniform(0.0, fault_length, n_bg)
    m_bg = _gr(rng, n_bg, b, m_min, m_max)
    u_bg = rng.random(n_bg)  # hypocentre position along each rupture

    n_after = rng.poisson(productivity * 10.0 ** (alpha * (m_bg - m_min)))
    has_fore = rng.random(n_bg) < foreshock_probability
    n_fore = np.where(has_fore, 1 + rng.poisson(foreshock_mean - 1.0, n_bg), 0)

    ell_bg = _rupture_length(m_bg, width, stress_drop)
    lo_bg = x_bg - u_bg * ell_bg
    centre_bg = lo_bg + 0.5 * ell_bg

    fam = [np.arange(n_bg)]
    kind = [np.zeros(n_bg, np.int8)]  # 0 background, 1 aftershock, 2 foreshock
    t_all, x_all, m_all = [t_bg], [x_bg], [m_bg]
    for count, sign, code in ((n_after, 1.0, 1), (n_fore, -1.0, 2)):
        owner = np.repeat(np.arange(n_bg), count)
        k = owner.size
        tau = _omori(rng, k, omori_c, omori_p, tau_max)
        t_all.append(t_bg[owner] + sign * tau)
        x_all.append(
            _reflect(
                centre_bg[owner] + spread * ell_bg[owner] * rng.standard_normal(k), fault_length
            )
        )
        m_all.append(_gr(rng, k, b, m_min, m_bg[owner]))
        fam.append(owner)
        kind.append(np.full(k, code, np.int8))
    t = np.concatenate(t_all)
    x = np.concatenate(x_all)
    m = np.concatenate(m_all)
    fam = np.concatenate(fam)
    kind = np.concatenate(kind)
    keep = (t >= 0.0) & (t <= duration)
    t, x, m, fam, kind = t[keep], x[keep], m[keep], fam[keep], kind[keep]

    u = rng.random(t.size)
    u[kind == 0] = u_bg[fam[kind == 0]]
    events, order = _catalogue(
        t,
        x,
        m,
        u,
        fault_length=fault_length,
        station_spacing=station_spacing,
        stress_drop=stress_drop,
        shear_modulus=shear_modulus,
        width=width,
        rupture_velocity=rupture_velocity,
        caller="family_sequence",
    )
    t, fam, kind = events["t_hypo"].to_numpy(), fam[order], kind[order]

    # truth: one family per background event (background events are never dropped),
    # numbered in order of each family's first event
    first = np.full(n_bg, np.inf)
    np.minimum.at(first, fam, t)
    number = np.empty(n_bg, np.int64)
    number[np.argsort(first, kind="stable")] = np.arange(n_bg)
    family_id = number[fam]
    main_row = np.full(n_bg, -1, np.int64)
    bg_rows = np.flatnonzero(kind == 0)
    main_row[fam[bg_rows]] = bg_rows
    size = np.bincount(family_id, minlength=n_bg)
    role = np.where(kind == 1, "aftershock", np.where(kind == 2, "foreshock", "mainshock"))
    role = np.where((kind == 0) & (size[family_id] == 1), "isolated", role)
    parent = np.where(kind == 0, -1, main_row[fam])
    events["family_id"] = family_id
    events["role"] = pd.array(role, dtype="str")
    events["parent_id"] = parent.astype(np.int64)
    events.attrs["units"] = column_units(events.columns)
    events.attrs["source"] = "labquake.catalog.sequences"
    events.attrs["seed"] = seed if isinstance(seed, int) else None
    return events


def assignment_accuracy(found: pd.DataFrame, truth: pd.DataFrame) -> float:
    """Fraction of events whose role and family mainshock both match the truth.

    An event counts as correctly assigned when its role is the true role and the
    mainshock of its family (itself when isolated) is the true one.  Both tables must
    have the same rows and ``family_id`` / ``role`` columns.
    """
    if len(found) != len(truth):
        raise ValueError(
            f"assignment_accuracy: found has {len(found)} rows, truth has {len(truth)}"
        )
    if len(found) == 0:
        return 1.0

    def mainshock_of(df):
        fam = df["family_id"].to_numpy()
        role = df["role"].to_numpy().astype(str)
        is_main = (role == "mainshock") | (role == "isolated")
        main = np.full(fam.max() + 1, -1, np.int64)
        rows = np.flatnonzero(is_main)
        main[fam[rows]] = rows
        return main[fam]

    same_role = found["role"].to_numpy().astype(str) == truth["role"].to_numpy().astype(str)
    same_main = mainshock_of(found) == mainshock_of(truth)
    return float(np.mean(same_role & same_main))


def _gr_productivity(b, alpha, m_min, m_max):
    """Mean of 10^(α (m - m_min)) over the Gutenberg–Richter law truncated to [m_min, m_max]."""
    beta, a, span = b * np.log(10.0), alpha * np.log(10.0), m_max - m_min
    norm_ = -np.expm1(-beta * span)
    if abs(a - beta) < 1e-12:
        return beta * span / norm_
    return beta * np.expm1((a - beta) * span) / ((a - beta) * norm_)


# ETAS parameter sets the families' default threshold is checked on (tests, benchmark,
# docs/families.md): keyword arguments of :func:`etas_sequence`
ETAS_SETS = {
    "A": {"rate": 300.0, "branching_ratio": 0.6},
    "B": {"rate": 150.0, "branching_ratio": 0.8, "omori_p": 1.2},
    "C": {"rate": 500.0, "branching_ratio": 0.5, "alpha": 0.8},
    "D": {"rate": 300.0, "branching_ratio": 0.7, "duration": 2.0, "omori_c": 1e-4, "spread": 2.0},
    "E": {"rate": 200.0, "branching_ratio": 0.75, "omori_p": 1.05, "alpha": 1.2},
}


def etas_sequence(
    rate: float = 300.0,
    *,
    duration: float = 1.0,
    fault_length: float = 0.016,
    m_min: float = -8.5,
    m_max: float = -7.0,
    b: float = 1.0,
    branching_ratio: float = 0.6,
    alpha: float = 1.0,
    omori_c: float = 1e-5,
    omori_p: float = 1.1,
    tau_max: float | None = None,
    spread: float = 1.0,
    spatial_q: float = 1.5,
    stress_drop: float = 1e6,
    shear_modulus: float = 27.1e9,
    width: float = 0.01,
    rupture_velocity: float = 2000.0,
    station_spacing: float | None = None,
    max_events: int = 1_000_000,
    seed=0,
) -> pd.DataFrame:
    """An ETAS-like catalogue on a 1-D fault, with every event's true parent.

    Background events are a Poisson process of ``rate`` [1/s] over ``[0, duration]`` [s],
    uniform along ``[0, fault_length]`` [m], with Gutenberg–Richter magnitudes in
    ``[m_min, m_max]``.  Every event of magnitude m (of any generation) triggers a Poisson
    number of offspring of mean :math:`K 10^{\\alpha (m - m_{min})}`, with K set so that
    the mean number of offspring per event is ``branching_ratio`` (< 1).  Offspring have
    magnitudes from the same law (independent of the parent), delays from the Omori–Utsu
    law :math:`p(\\tau) = (p - 1) c^{p-1} (\\tau + c)^{-p}` (``tau_max=None``, needs
    p > 1; otherwise truncated to ``[0, tau_max]``), and positions at a distance from the
    parent's hypocentre drawn from the power law

    .. math::

        f(r) \\propto \\left(1 + (r / d)^2\\right)^{-q}, \\qquad
        d = \\text{spread} \\cdot \\ell(m_{parent}),

    (a Student t with ν = 2q − 1 degrees of freedom, scaled by :math:`d / \\sqrt{\\nu}`),
    ℓ(m) being the crack length of :func:`family_sequence` (so the distances grow as
    :math:`10^{0.75 m}`), reflected into the fault.  Offspring after ``duration`` are
    dropped with their own offspring, as a finite record would.

    Parameters
    ----------
    rate : float
        Background rate [1/s].
    duration, fault_length : float
        Record length [s] and fault length [m].
    m_min, m_max, b : float
        Magnitude range and b-value.
    branching_ratio, alpha : float
        Mean offspring per event n (0 <= n < 1) and the productivity exponent α.
    omori_c, omori_p, tau_max : float
        Omori–Utsu c [s], p and, optionally, the longest delay [s].
    spread, spatial_q : float
        Distance scale in parent rupture lengths, and the exponent q > 1/2 of the kernel.
    stress_drop, shear_modulus, width, rupture_velocity, station_spacing :
        As in :func:`family_sequence` (size scaling and optional station grid).
    max_events : int
        Refuse catalogues larger than this (a guard against near-critical parameters).
    seed : int or numpy.random.Generator

    Returns
    -------
    pandas.DataFrame
        Catalogue columns as :func:`family_sequence`, in time order, plus the truth:
        ``parent_id`` (``event_id`` of the triggering event, -1 for background),
        ``generation`` (0 for background), ``family_id`` (the tree of one background
        event, numbered in order of its first event) and ``role`` (in each tree of two or
        more events the largest, earliest on ties, is the mainshock, earlier members are
        foreshocks and later ones aftershocks, as :func:`~labquake.catalog.cluster_events`
        names them).
    """
    rng = np.random.default_rng(seed)
    for name, v in (
        ("rate", rate),
        ("duration", duration),
        ("fault_length", fault_length),
        ("omori_c", omori_c),
        ("spread", spread),
        ("stress_drop", stress_drop),
        ("width", width),
    ):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"etas_sequence: {name}={v!r}; expected a finite value > 0")
    if not m_max > m_min:
        raise ValueError(f"etas_sequence: m_max={m_max!r} must exceed m_min={m_min!r}")
    if not 0.0 <= branching_ratio < 1.0:
        raise ValueError(
            f"etas_sequence: branching_ratio={branching_ratio!r}; expected 0 <= n < 1 "
            "(n >= 1 is supercritical)"
        )
    if tau_max is None and not omori_p > 1.0:
        raise ValueError(f"etas_sequence: omori_p={omori_p!r} needs tau_max (p <= 1)")
    if tau_max is not None and not (np.isfinite(tau_max) and tau_max > 0):
        raise ValueError(f"etas_sequence: tau_max={tau_max!r}; expected a finite value > 0")
    if not spatial_q > 0.5:
        raise ValueError(f"etas_sequence: spatial_q={spatial_q!r}; expected > 0.5")
    nu = 2.0 * spatial_q - 1.0
    k_prod = branching_ratio / _gr_productivity(b, alpha, m_min, m_max)

    n_bg = int(rng.poisson(rate * duration))
    t = np.sort(rng.uniform(0.0, duration, n_bg))
    x = rng.uniform(0.0, fault_length, n_bg)
    m = _gr(rng, n_bg, b, m_min, m_max)
    parent = np.full(n_bg, -1, np.int64)
    generation = np.zeros(n_bg, np.int64)
    current = np.arange(n_bg)
    level = 0
    while current.size:
        level += 1
        count = rng.poisson(k_prod * 10.0 ** (alpha * (m[current] - m_min)))
        owner = np.repeat(current, count)
        k = owner.size
        if tau_max is None:
            tau = omori_c * np.expm1(-np.log1p(-rng.random(k)) / (omori_p - 1.0))
        else:
            tau = _omori(rng, k, omori_c, omori_p, tau_max)
        scale = spread * _rupture_length(m[owner], width, stress_drop) / np.sqrt(nu)
        tc = t[owner] + tau
        xc = _reflect(x[owner] + scale * rng.standard_t(nu, k), fault_length)
        mc = _gr(rng, k, b, m_min, m_max)
        keep = tc <= duration
        start = t.size
        t = np.r_[t, tc[keep]]
        x = np.r_[x, xc[keep]]
        m = np.r_[m, mc[keep]]
        parent = np.r_[parent, owner[keep]]
        generation = np.r_[generation, np.full(int(keep.sum()), level, np.int64)]
        if t.size > max_events:
            raise ValueError(
                f"etas_sequence: more than max_events={max_events} events (generation "
                f"{level}); lower rate, duration or branching_ratio={branching_ratio}"
            )
        current = np.arange(start, t.size)
    # background ancestor: parents precede their offspring in this (generation) order
    root = np.arange(t.size)
    for i in np.flatnonzero(parent >= 0):
        root[i] = root[parent[i]]

    u = rng.random(t.size)
    events, order = _catalogue(
        t,
        x,
        m,
        u,
        fault_length=fault_length,
        station_spacing=station_spacing,
        stress_drop=stress_drop,
        shear_modulus=shear_modulus,
        width=width,
        rupture_velocity=rupture_velocity,
        caller="etas_sequence",
    )
    rank = np.empty(t.size, np.int64)
    rank[order] = np.arange(t.size)
    par = parent[order]
    parent_id = np.where(par >= 0, rank[np.maximum(par, 0)], -1)
    from .cluster import _roles

    family_id, role, _ = _roles(
        rank[root[order]], events["magnitude"].to_numpy(), events["t_hypo"].to_numpy()
    )
    events["family_id"] = family_id
    events["role"] = pd.array(role.astype(str), dtype="str")
    events["parent_id"] = parent_id.astype(np.int64)
    events["generation"] = generation[order]
    units = column_units(events.columns.drop("generation"))
    units["generation"] = "1"
    events.attrs["units"] = units
    events.attrs["source"] = "labquake.catalog.sequences.etas_sequence"
    events.attrs["seed"] = seed if isinstance(seed, int) else None
    events.attrs["branching_ratio"] = float(branching_ratio)
    return events


YEAR = 365.25 * 86400.0
"""A Julian year [s]."""
SWISS_RECTANGLE = (45.8, 47.8, 5.9, 10.5)
"""(latitude min, max, longitude min, max) [degrees] of a rectangle around Switzerland."""
_EARTH_RADIUS = 6_371_000.0  # [m], as labquake.catalog.cluster.EARTH_RADIUS

# ETAS parameter sets on the map the default threshold is checked on (tests,
# docs/families.md "Families on the map"): keyword arguments of etas_sequence_map
ETAS_MAP_SETS = {
    "M1": {},
    "M2": {"rate": 60.0 / YEAR, "branching_ratio": 0.5, "spread": 1000.0},
    "M3": {"rate": 10.0 / YEAR, "branching_ratio": 0.75, "omori_p": 1.2, "alpha": 0.9},
}


def _destination(lat, lon, distance, bearing):
    """Point at ``distance`` [m] along the great circle leaving (lat, lon) [degrees] at
    ``bearing`` [rad from north]: latitude and longitude [degrees], longitude in (-180,
    180]."""
    p1, l1 = np.deg2rad(lat), np.deg2rad(lon)
    delta = np.asarray(distance) / _EARTH_RADIUS
    sin_p2 = np.sin(p1) * np.cos(delta) + np.cos(p1) * np.sin(delta) * np.cos(bearing)
    p2 = np.arcsin(np.clip(sin_p2, -1.0, 1.0))
    l2 = l1 + np.arctan2(
        np.sin(bearing) * np.sin(delta) * np.cos(p1), np.cos(delta) - np.sin(p1) * sin_p2
    )
    lon2 = np.rad2deg(l2)
    return np.rad2deg(p2), lon2 - 360.0 * np.floor((lon2 + 180.0) / 360.0)


def etas_sequence_map(
    rate: float = 20.0 / YEAR,
    *,
    duration: float = 10.0 * YEAR,
    region: tuple[float, float, float, float] = SWISS_RECTANGLE,
    depth_range: tuple[float, float] = (0.0, 25e3),
    m_min: float = 2.0,
    m_max: float = 5.0,
    b: float = 1.0,
    branching_ratio: float = 0.6,
    alpha: float = 1.0,
    omori_c: float = 864.0,
    omori_p: float = 1.1,
    tau_max: float | None = None,
    spread: float = 300.0,
    spread_exponent: float = 0.5,
    spatial_q: float = 1.5,
    max_events: int = 1_000_000,
    seed=0,
) -> pd.DataFrame:
    """An ETAS catalogue on the map, in a latitude–longitude rectangle, with true parents.

    The process of :func:`etas_sequence` in map coordinates.  Background events are a
    Poisson process of ``rate`` [1/s] over ``[0, duration]`` [s], uniform over the area of
    ``region`` = (lat_min, lat_max, lon_min, lon_max) [degrees] on the sphere (uniform in
    longitude and in sin latitude) and in depth over ``depth_range`` [m], with
    Gutenberg–Richter magnitudes in ``[m_min, m_max]``.  Every event of magnitude m
    triggers a Poisson number of offspring of mean :math:`K 10^{\\alpha (m - m_{min})}`
    (K set so that the mean number per event is ``branching_ratio``), with magnitudes
    from the same law, Omori–Utsu delays as :func:`etas_sequence`, and epicentres at a
    great-circle distance r and a uniform bearing from the parent's epicentre, r drawn
    from the isotropic 2-D power-law kernel (per unit area; Ogata 1998, Ann. Inst. Stat.
    Math. 50, 379–402)

    .. math::

        f(x, y) = \\frac{q - 1}{\\pi d^2} \\left(1 + \\frac{r^2}{d^2}\\right)^{-q}, \\qquad
        P(> r) = \\left(1 + \\frac{r^2}{d^2}\\right)^{1 - q}, \\qquad
        d = \\text{spread} \\cdot 10^{\\gamma (m_{parent} - m_{min})},

    q = ``spatial_q`` > 1, γ = ``spread_exponent`` (0.5: d grows as the rupture length),
    ``spread`` [m] the scale d of a parent at m_min.  The offspring's depth is the parent's
    plus a Gaussian of standard deviation d, reflected into ``depth_range``.  Offspring
    outside the rectangle or after ``duration`` are dropped with their own offspring, as a
    regional catalogue of finite length would miss them.

    Parameters
    ----------
    rate : float
        Background rate [1/s] (default 20 per year; ``YEAR`` is the Julian year [s]).
    duration : float
        Record length [s] (default 10 years).
    region : tuple of 4 floats
        (lat_min, lat_max, lon_min, lon_max) [degrees]; default :data:`SWISS_RECTANGLE`.
    depth_range : tuple of 2 floats
        Depths [m below sea level] of the background, and the range offspring depths are
        reflected into.
    m_min, m_max, b : float
        Magnitude range and b-value.
    branching_ratio, alpha : float
        Mean offspring per event n (0 <= n < 1) and the productivity exponent α.
    omori_c, omori_p, tau_max : float
        Omori–Utsu c [s] (default 0.01 day), p and, optionally, the longest delay [s].
    spread, spread_exponent, spatial_q : float
        d [m] of a parent at ``m_min``, γ, and q > 1 of the spatial kernel.
    max_events : int
        Refuse catalogues larger than this (a guard against near-critical parameters).
    seed : int or numpy.random.Generator

    Returns
    -------
    pandas.DataFrame
        In time order: ``event_id``, ``t_hypo`` [s], ``latitude``, ``longitude``
        [degrees], ``depth`` [m below sea level], ``magnitude``, and the truth as
        :func:`etas_sequence` (``parent_id``, ``generation``, ``family_id``, ``role``).
    """
    rng = np.random.default_rng(seed)
    lat_min, lat_max, lon_min, lon_max = (float(v) for v in region)
    z_min, z_max = (float(v) for v in depth_range)
    for name, v in (
        ("rate", rate),
        ("duration", duration),
        ("omori_c", omori_c),
        ("spread", spread),
    ):
        if not (np.isfinite(v) and v > 0):
            raise ValueError(f"etas_sequence_map: {name}={v!r}; expected a finite value > 0")
    if not (-90.0 <= lat_min < lat_max <= 90.0 and lon_min < lon_max <= lon_min + 360.0):
        raise ValueError(
            f"etas_sequence_map: region={region!r}; expected (lat_min, lat_max, lon_min, "
            "lon_max) with -90 <= lat_min < lat_max <= 90 and lon_min < lon_max"
        )
    if not z_min <= z_max:
        raise ValueError(f"etas_sequence_map: depth_range={depth_range!r}; expected (min, max)")
    if not m_max > m_min:
        raise ValueError(f"etas_sequence_map: m_max={m_max!r} must exceed m_min={m_min!r}")
    if not 0.0 <= branching_ratio < 1.0:
        raise ValueError(
            f"etas_sequence_map: branching_ratio={branching_ratio!r}; expected 0 <= n < 1 "
            "(n >= 1 is supercritical)"
        )
    if tau_max is None and not omori_p > 1.0:
        raise ValueError(f"etas_sequence_map: omori_p={omori_p!r} needs tau_max (p <= 1)")
    if not spatial_q > 1.0:
        raise ValueError(f"etas_sequence_map: spatial_q={spatial_q!r}; expected > 1")
    k_prod = branching_ratio / _gr_productivity(b, alpha, m_min, m_max)

    def inside(la, lo):
        lo = lon_min + np.mod(lo - lon_min, 360.0)  # the rectangle's own longitude range
        return (la >= lat_min) & (la <= lat_max) & (lo <= lon_max), lo

    n_bg = int(rng.poisson(rate * duration))
    t = np.sort(rng.uniform(0.0, duration, n_bg))
    s_lo, s_hi = np.sin(np.deg2rad(lat_min)), np.sin(np.deg2rad(lat_max))
    lat = np.rad2deg(np.arcsin(rng.uniform(s_lo, s_hi, n_bg)))
    lon = rng.uniform(lon_min, lon_max, n_bg)
    z = rng.uniform(z_min, z_max, n_bg)
    m = _gr(rng, n_bg, b, m_min, m_max)
    parent = np.full(n_bg, -1, np.int64)
    generation = np.zeros(n_bg, np.int64)
    current = np.arange(n_bg)
    level = 0
    while current.size:
        level += 1
        count = rng.poisson(k_prod * 10.0 ** (alpha * (m[current] - m_min)))
        owner = np.repeat(current, count)
        k = owner.size
        if tau_max is None:
            tau = omori_c * np.expm1(-np.log1p(-rng.random(k)) / (omori_p - 1.0))
        else:
            tau = _omori(rng, k, omori_c, omori_p, tau_max)
        d = spread * 10.0 ** (spread_exponent * (m[owner] - m_min))
        r = d * np.sqrt(np.expm1(np.log1p(-rng.random(k)) / (1.0 - spatial_q)))
        la, lo = _destination(lat[owner], lon[owner], r, rng.uniform(0.0, 2.0 * np.pi, k))
        if z_max > z_min:
            zc = z_min + _reflect(z[owner] + d * rng.standard_normal(k) - z_min, z_max - z_min)
        else:
            zc = np.full(k, z_min)
        tc = t[owner] + tau
        mc = _gr(rng, k, b, m_min, m_max)
        ok, lo = inside(la, lo)
        keep = (tc <= duration) & ok
        start = t.size
        t = np.r_[t, tc[keep]]
        lat = np.r_[lat, la[keep]]
        lon = np.r_[lon, lo[keep]]
        z = np.r_[z, zc[keep]]
        m = np.r_[m, mc[keep]]
        parent = np.r_[parent, owner[keep]]
        generation = np.r_[generation, np.full(int(keep.sum()), level, np.int64)]
        if t.size > max_events:
            raise ValueError(
                f"etas_sequence_map: more than max_events={max_events} events (generation "
                f"{level}); lower rate, duration or branching_ratio={branching_ratio}"
            )
        current = np.arange(start, t.size)
    root = np.arange(t.size)
    for i in np.flatnonzero(parent >= 0):
        root[i] = root[parent[i]]

    order = np.lexsort((np.arange(t.size), t))
    rank = np.empty(t.size, np.int64)
    rank[order] = np.arange(t.size)
    par = parent[order]
    events = pd.DataFrame(
        {
            "event_id": np.arange(t.size, dtype=np.int64),
            "t_hypo": t[order],
            "latitude": lat[order],
            "longitude": lon[order],
            "depth": z[order],
            "magnitude": m[order],
        }
    )
    from .cluster import _roles

    family_id, role, _ = _roles(
        rank[root[order]], events["magnitude"].to_numpy(), events["t_hypo"].to_numpy()
    )
    events["family_id"] = family_id
    events["role"] = pd.array(role.astype(str), dtype="str")
    events["parent_id"] = np.where(par >= 0, rank[np.maximum(par, 0)], -1).astype(np.int64)
    events["generation"] = generation[order]
    units = column_units(events.columns.drop("generation"))
    units["generation"] = "1"
    events.attrs["units"] = units
    events.attrs["source"] = "labquake.catalog.sequences.etas_sequence_map"
    events.attrs["seed"] = seed if isinstance(seed, int) else None
    events.attrs["branching_ratio"] = float(branching_ratio)
    events.attrs["region"] = [lat_min, lat_max, lon_min, lon_max]
    return events


def triggered_f1(found: pd.DataFrame, truth: pd.DataFrame) -> dict:
    """Precision, recall and F1 of "triggered" (the event has a parent).

    An event is found triggered when ``found["parent_id"] >= 0`` (a link below η0) and
    truly triggered when ``truth["parent_id"] >= 0``; which parent is not checked.
    Returns ``precision``, ``recall``, ``f1`` and the counts ``tp``, ``found``, ``true``.
    """
    if len(found) != len(truth):
        raise ValueError(f"triggered_f1: found has {len(found)} rows, truth has {len(truth)}")
    pred = found["parent_id"].to_numpy() >= 0
    true = truth["parent_id"].to_numpy() >= 0
    tp = int(np.sum(pred & true))
    n_pred, n_true = int(pred.sum()), int(true.sum())
    precision = tp / n_pred if n_pred else 1.0
    recall = tp / n_true if n_true else 1.0
    f1 = 2.0 * tp / (n_pred + n_true) if n_pred + n_true else 1.0
    return {
        "precision": precision,
        "recall": recall,
        "f1": f1,
        "tp": tp,
        "found": n_pred,
        "true": n_true,
    }


def best_triggered_f1(found: pd.DataFrame, truth: pd.DataFrame) -> dict:
    """The best F1 of "triggered" over all thresholds η0 in hindsight.

    ``found`` is a :func:`~labquake.catalog.cluster_events` table (its ``eta`` and
    ``nearest_id``): the events linked at a threshold are those with a nearest neighbour
    and η below it.  Every threshold between consecutive η values is tried; returns
    ``f1``, ``log10_eta0`` (the midpoint of the best gap, in log10 η) and ``found``
    (the number of links it keeps).
    """
    if len(found) != len(truth):
        raise ValueError(f"best_triggered_f1: found has {len(found)} rows, truth has {len(truth)}")
    true = truth["parent_id"].to_numpy() >= 0
    has = found["nearest_id"].to_numpy() >= 0
    with np.errstate(divide="ignore"):
        y = np.where(has, np.log10(found["eta"].to_numpy()), np.inf)
    order = np.argsort(y, kind="stable")
    ys, hit = y[order], true[order]
    k = np.arange(1, ys.size + 1)
    f1 = 2.0 * np.cumsum(hit) / (k + true.sum())
    f1[~np.isfinite(ys) & (ys > 0)] = -1.0  # no link: cannot be kept
    f1[:-1][ys[1:] == ys[:-1]] = -1.0  # a threshold cannot split equal values
    candidates = np.r_[0.0 if true.sum() else 1.0, f1]  # keeping nothing
    i = int(np.argmax(candidates))
    if i == 0:
        return {"f1": float(candidates[0]), "log10_eta0": -np.inf, "found": 0}
    lo = ys[i - 1]
    hi = ys[i] if i < ys.size and np.isfinite(ys[i]) else lo + 1.0
    return {"f1": float(f1[i - 1]), "log10_eta0": float(0.5 * (lo + hi)), "found": i}
