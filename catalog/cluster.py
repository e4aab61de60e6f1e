"""Event families: nearest-neighbour (Zaliapin–Ben-Zion) and space–time-window clustering.

Reference: Zaliapin, Gabrielov, Keilis-Borok & Wong (2008), Phys. Rev. Lett. 101, 018501;
Zaliapin & Ben-Zion (2013), J. Geophys. Res. 118, 2847–2864 (doi:10.1002/jgrb.50179);
Zaliapin & Ben-Zion (2020), J. Geophys. Res. 125, e2018JB017120 (randomized catalogues);
Gardner & Knopoff (1974), Bull. Seismol. Soc. Am. 64, 1363–1367 (windows).

For every event ``j`` the parent is the strictly earlier event ``i`` with the smallest

.. math::

    \\eta_{ij} = t_{ij}\\, r_{ij}^{d_f}\\, 10^{-b m_i}, \\qquad
    T_{ij} = t_{ij}\\, 10^{-q b m_i}, \\qquad R_{ij} = r_{ij}^{d_f}\\, 10^{-(1-q) b m_i},

so that :math:`\\eta = T R`; :math:`t_{ij}` [s] is the time from the parent to the child
and :math:`r_{ij}` [m] the distance along the fault (hypocentre to hypocentre, or from the
child's hypocentre to the parent's rupture) or, for catalogues with ``latitude`` and
``longitude``, on the map (great-circle epicentral or straight-line hypocentral distance on
a sphere of radius 6371 km, :mod:`labquake.catalog._cluster_map_kernels`), floored at
``r_min``.  The links with
:math:`\\eta < \\eta_0` form trees (families); :math:`\\eta_0` is given or estimated
(:mod:`labquake.catalog._eta_threshold`): the antimode of a two-component Gaussian
mixture on :math:`\\log_{10}\\eta` when its modes are clearly separated, otherwise a
two-component mixture in :math:`(\\log_{10} T, \\log_{10} R)` checked against
time-randomized copies of the catalogue (Zaliapin & Ben-Zion 2013, 2020).
docs/physics.md ("Events") fixes the definitions; ``docs/families.md`` the defaults.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from labquake.data_schema import column_units, in_schema_units
from labquake.data_schema.catalog import check_rows

from . import _cluster_kernels as _k
from . import _cluster_map_kernels as _mk
from ._eta_threshold import RANDOM_SEED, RULES_2D, THRESHOLD_METHODS, estimate_eta0_auto

__all__ = [
    "DISTANCES",
    "D_F_DEFAULTS",
    "EARTH_RADIUS",
    "MAP_DISTANCES",
    "cluster_events",
    "epicentral_distance",
    "hypocentral_distance",
    "nearest_neighbours",
    "nearest_neighbours_map",
    "resolve_distance",
    "window_clusters",
]

EARTH_RADIUS = _mk.EARTH_RADIUS
"""Radius of the sphere of the map distances [m]."""
ALONG_FAULT_DISTANCES = ("hypocentre", "rupture")
MAP_DISTANCES = ("epicentral", "hypocentral")
DISTANCES = ("auto", *ALONG_FAULT_DISTANCES, *MAP_DISTANCES)
"""``distance`` of :func:`cluster_events`; ``"auto"`` is resolved by :func:`resolve_distance`."""
_DISTANCES = DISTANCES
D_F_DEFAULTS = {"hypocentre": 1.0, "rupture": 1.0, "epicentral": 1.6, "hypocentral": 2.2}
"""Default fractal dimension of each distance: 1 on a line; 1.6 for epicentres (Zaliapin &
Ben-Zion 2013, J. Geophys. Res. 118, 2847–2864); 2.2 for hypocentres, the correlation
dimension of shallow hypocentres (Kagan 2007, Geophys. J. Int. 168, 1175–1194:
2.20 ± 0.05)."""
DISTANCE_LABELS = {
    "hypocentre": "along-fault x_hypo",
    "rupture": "along-fault rupture edge",
    "epicentral": "great-circle epicentral",
    "hypocentral": "hypocentral",
}
"""How the summary of ``labquake cluster`` names each distance."""
# latitude, longitude, depth: (low, high, what is expected)
_MAP_RANGES = {
    "latitude": (-90.0, 90.0, "a finite latitude in [-90, 90] degrees"),
    "longitude": (-180.0, 360.0, "a finite longitude in [-180, 360] degrees"),
    "depth": (-10e3, 1000e3, "a finite depth in [-10000, 1e6] m below sea level"),
}
_METHODS = ("nearest-neighbour", "window")
# keyword options of the window method (see window_clusters)
WINDOW_OPTIONS = (
    "window_time",
    "window_space",
    "window_magnitude",
    "time_exponent",
    "space_exponent",
    "foreshock_fraction",
)
OUTPUT_COLUMNS = ("family_id", "role", "parent_id", "nearest_id", "eta", "T", "R")


def _column(events: pd.DataFrame, name: str) -> np.ndarray:
    if name not in events.columns:
        raise ValueError(f"cluster_events: the catalogue has no column {name!r}")
    values = events[name].to_numpy(dtype=np.float64)
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"cluster_events: column {name!r} has the non-finite value "
            f"{float(values[row])!r} at row {row}; expected finite values "
            "(drop or fill such events before clustering)"
        )
    return values


def _positive(name, value, allow_zero=False):
    value = float(value)
    ok = value >= 0.0 if allow_zero else value > 0.0
    if not (np.isfinite(value) and ok):
        expected = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"cluster_events: {name}={value!r}; expected a finite value {expected}")
    return value


def _sources(events, distance):
    """Child positions and parent source intervals, in the table's row order."""
    x = _column(events, "x_hypo")
    if distance == "hypocentre":
        return x, x, x
    if distance == "rupture":
        lo = _column(events, "x_min")
        hi = _column(events, "x_max")
        bad = lo > hi
        if bad.any():
            row = int(np.flatnonzero(bad)[0])
            raise ValueError(f"cluster_events: row {row} has x_min > x_max")
        return x, lo, hi
    raise ValueError(f"cluster_events: distance={distance!r}; expected one of {_DISTANCES}")


def resolve_distance(columns, distance: str = "auto") -> str:
    """The distance ``cluster_events`` uses for a table with these ``columns``.

    ``"auto"``: ``"epicentral"`` when the table has ``latitude`` and ``longitude``
    columns (a seismological catalogue, :func:`labquake.catalog.read_quakeml`), otherwise
    ``"hypocentre"`` (the along-fault ``x_hypo`` of a lab or simulated catalogue).  Any
    other value of :data:`DISTANCES` is returned as it is.
    """
    if distance not in DISTANCES:
        raise ValueError(f"cluster_events: distance={distance!r}; expected one of {DISTANCES}")
    if distance != "auto":
        return distance
    have = [name for name in ("latitude", "longitude") if name in columns]
    if len(have) == 1:
        other = "longitude" if have == ["latitude"] else "latitude"
        raise ValueError(
            f"cluster_events: the catalogue has a {have[0]!r} column but no {other!r}; "
            "expected both (map distances) or neither (along-fault x_hypo)"
        )
    return "epicentral" if have else "hypocentre"


def _check_map(name, values, distance) -> np.ndarray:
    """``values`` of the map field ``name`` as float64, or a one-line error naming it."""
    low, high, expected = _MAP_RANGES[name]
    values = np.ascontiguousarray(values, dtype=np.float64)
    bad = ~(np.isfinite(values) & (values >= low) & (values <= high))
    if bad.any():
        row = int(np.flatnonzero(bad)[0])
        raise ValueError(
            f"cluster_events: {name} = {float(values[row])!r} at row {row} "
            f"(distance={distance!r}); expected {expected}"
        )
    return values


def _map_positions(events, distance):
    """latitude, longitude [degrees] and depth [m] (None for epicentral) of the rows."""
    need = ("latitude", "longitude") + (("depth",) if distance == "hypocentral" else ())
    units = {"latitude": "degrees", "longitude": "degrees", "depth": "m below sea level"}
    for name in need:
        if name not in events.columns:
            raise ValueError(
                f"cluster_events: distance={distance!r} needs a {name!r} column "
                f"[{units[name]}]; the catalogue has none"
            )
    values = [_check_map(name, events[name].to_numpy(dtype=np.float64), distance)
              for name in need]  # fmt: skip
    return values[0], values[1], values[2] if distance == "hypocentral" else None


def _map_arrays(latitude, longitude, depth):
    """Radians, cos(latitude) and radius R - depth [m] of the events."""
    lat = np.deg2rad(latitude)
    lon = np.deg2rad(longitude)
    rad = EARTH_RADIUS - (np.zeros_like(lat) if depth is None else depth)
    return lat, np.cos(lat), lon, np.ascontiguousarray(rad, dtype=np.float64)


def epicentral_distance(lat1, lon1, lat2, lon2):
    """Great-circle distance [m] between points given in degrees (haversine formula on a
    sphere of radius :data:`EARTH_RADIUS` = 6371 km); broadcasts like NumPy."""
    p1, p2 = np.deg2rad(lat1), np.deg2rad(lat2)
    h = (
        np.sin(0.5 * (p2 - p1)) ** 2
        + np.cos(p1) * np.cos(p2) * np.sin(0.5 * np.deg2rad(np.subtract(lon2, lon1))) ** 2
    )
    return 2.0 * EARTH_RADIUS * np.arcsin(np.sqrt(np.clip(h, 0.0, 1.0)))


def hypocentral_distance(lat1, lon1, depth1, lat2, lon2, depth2):
    """Straight-line distance [m] between two hypocentres (degrees, depths in m below sea
    level) on a sphere of radius :data:`EARTH_RADIUS`:
    sqrt((ρ1 − ρ2)² + 4 ρ1 ρ2 h), ρ = R − depth, h the haversine of the central angle
    (the law of cosines, sqrt(ρ1² + ρ2² − 2 ρ1 ρ2 cos Δσ), without its cancellation)."""
    p1, p2 = np.deg2rad(lat1), np.deg2rad(lat2)
    h = (
        np.sin(0.5 * (p2 - p1)) ** 2
        + np.cos(p1) * np.cos(p2) * np.sin(0.5 * np.deg2rad(np.subtract(lon2, lon1))) ** 2
    )
    r1 = EARTH_RADIUS - np.asarray(depth1, dtype=np.float64)
    r2 = EARTH_RADIUS - np.asarray(depth2, dtype=np.float64)
    return np.sqrt((r1 - r2) ** 2 + 4.0 * r1 * r2 * np.clip(h, 0.0, 1.0))


R_MIN_QUANTILE = 0.1
"""Quantile of the nearest-distinct-neighbour distances that is the map distance floor."""


def default_r_min_map(latitude, longitude, depth=None) -> float:
    """Distance floor of the map distances [m]: the :data:`R_MIN_QUANTILE` (10 %) quantile,
    over the distinct positions, of the distance to the nearest other distinct position
    (great-circle, or hypocentral with ``depth``); 1.0 with fewer than two distinct
    positions.

    Not the median, as along the fault (:func:`default_r_min`): on a map the background
    events are spread over the whole region, so the median spacing is that of the
    background (kilometres), wider than most parent–child distances, and flooring them to
    it loses the spatial information of the clustered events (``docs/families.md``,
    "Families on the map").  The low quantile is the spacing of the closest positions:
    for coordinates rounded to a grid it is at least the grid step, and about one step
    for clustered catalogues (0.75–1.3 km for 0.01° in Switzerland)."""
    from scipy.spatial import cKDTree

    cols = [np.asarray(latitude, np.float64), np.mod(np.asarray(longitude, np.float64), 360.0)]
    if depth is not None:
        cols.append(np.asarray(depth, np.float64))
    u = np.unique(np.column_stack(cols), axis=0)
    if u.shape[0] < 2:
        return 1.0
    lat, coslat, lon, rad = _map_arrays(u[:, 0], u[:, 1], u[:, 2] if depth is not None else None)
    xyz = _mk.cartesian(lat, coslat, lon, rad, depth is not None)
    _, nearest = cKDTree(xyz).query(xyz, k=2)
    j = nearest[:, 1]
    if depth is None:
        r = epicentral_distance(u[:, 0], u[:, 1], u[j, 0], u[j, 1])
    else:
        r = hypocentral_distance(u[:, 0], u[:, 1], u[:, 2], u[j, 0], u[j, 1], u[j, 2])
    return float(np.quantile(r, R_MIN_QUANTILE))


def default_r_min(positions) -> float:
    """Distance floor: the median gap between distinct sorted positions [m].

    For hypocentres on a station grid this is the station spacing; for continuous
    positions it is the typical spacing of neighbouring events.  It scales with the length
    unit, so clustering does not depend on it.  Returns 1.0 when fewer than two distinct
    positions exist (any positive value gives the same parents then).
    """
    u = np.unique(np.asarray(positions, dtype=np.float64))
    if u.size < 2:
        return 1.0
    return float(np.median(np.diff(u)))


def nearest_neighbours(
    t,
    x,
    magnitude,
    *,
    lo=None,
    hi=None,
    b=1.0,
    d_f=1.0,
    q=0.5,
    r_min=None,
    leaf_size=32,
    brute_force=False,
):
    """Nearest-neighbour parent of every event and the rescaled components of the link.

    Parameters
    ----------
    t : array_like of shape (n,)
        Event times [s] (any order).
    x : array_like of shape (n,)
        Hypocentres along the fault [m].
    magnitude : array_like of shape (n,)
        Magnitudes (the parent's magnitude enters η).
    lo, hi : array_like of shape (n,), optional
        Source intervals of the events as parents [m] (rupture ends for the rupture-edge
        distance); default ``x`` (hypocentre distance).
    b : float, default 1.0
        b-value weighting the parent magnitude.
    d_f : float, default 1.0
        Fractal dimension of the hypocentres (1 on a line).
    q : float, default 0.5
        Split of the magnitude term between T and R.
    r_min : float, optional
        Distance floor [m]: closer pairs count as ``r_min`` apart (default: the median
        gap between the distinct source centres, ``labquake.catalog.cluster.default_r_min``).
    leaf_size : int, default 32
        Events per leaf of the search tree (speed only).
    brute_force : bool, default False
        Use the O(N²) reference search (same result).

    Returns
    -------
    parent : ndarray of int64, shape (n,)
        Row index of the parent, -1 for an event without earlier events.
    eta, T, R : ndarray of float64, shape (n,)
        η [s m^d_f], T [s] and R [m^d_f] of the link (NaN without parent).
    """
    t = np.ascontiguousarray(t, dtype=np.float64)
    x = np.ascontiguousarray(x, dtype=np.float64)
    m = np.ascontiguousarray(magnitude, dtype=np.float64)
    lo = x if lo is None else np.ascontiguousarray(lo, dtype=np.float64)
    hi = x if hi is None else np.ascontiguousarray(hi, dtype=np.float64)
    n = t.shape[0]
    for name, arr in (("x", x), ("magnitude", m), ("lo", lo), ("hi", hi)):
        if arr.shape != (n,):
            raise ValueError(f"nearest_neighbours: {name} has shape {arr.shape}; expected ({n},)")
    b = _positive("b", b, allow_zero=True)
    d_f = _positive("d_f", d_f)
    q = float(q)
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"cluster_events: q={q!r}; expected 0 <= q <= 1")
    if r_min is None:
        r_min = default_r_min(0.5 * (lo + hi))
    r_min = _positive("r_min", r_min, allow_zero=True)
    leaf_size = int(leaf_size)
    if leaf_size < 1:
        raise ValueError(f"cluster_events: leaf_size={leaf_size!r}; expected >= 1")

    order = np.argsort(t, kind="stable")
    ts, xs, los, his, ms = t[order], x[order], lo[order], hi[order], m[order]
    if brute_force:
        par_s, log_eta_s = _k.nearest_neighbour_brute(ts, xs, los, his, ms, d_f, b, r_min)
    else:
        par_s, log_eta_s = _k.nearest_neighbour_tree(ts, xs, los, his, ms, d_f, b, r_min, leaf_size)
    parent = np.full(n, -1, np.int64)
    has = par_s >= 0
    parent[order[has]] = order[par_s[has]]
    log_eta = np.full(n, np.nan)
    log_eta[order[has]] = log_eta_s[has]
    pm = np.where(parent >= 0, m[np.maximum(parent, 0)], np.nan)
    dt = np.where(parent >= 0, t - t[np.maximum(parent, 0)], np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_t = np.log10(dt) - q * b * pm
    log_r = log_eta - log_t  # exact split of the minimised value
    return parent, 10.0**log_eta, 10.0**log_t, 10.0**log_r


def nearest_neighbours_map(
    t,
    latitude,
    longitude,
    magnitude,
    *,
    depth=None,
    b=1.0,
    d_f=None,
    q=0.5,
    r_min=None,
    leaf_size=32,
    brute_force=False,
):
    """Nearest-neighbour parents with map distances (the counterpart of
    :func:`nearest_neighbours`).

    Parameters
    ----------
    t : array_like of shape (n,)
        Event times [s] (any order).
    latitude, longitude : array_like of shape (n,)
        Epicentres [degrees]; latitude in [-90, 90], longitude in [-180, 360].
    magnitude : array_like of shape (n,)
        Magnitudes.
    depth : array_like of shape (n,), optional
        Depths [m below sea level].  Given: the hypocentral (straight-line) distance;
        otherwise the great-circle epicentral distance (haversine, sphere of radius
        6371 km): ``hypocentral_distance`` and ``epicentral_distance`` of
        ``labquake.catalog.cluster``.
    b : float, default 1.0
        b-value weighting the parent magnitude.
    d_f : float, optional
        Fractal dimension (default 1.6 epicentral, 2.2 hypocentral:
        ``labquake.catalog.cluster.D_F_DEFAULTS``).
    q : float, default 0.5
        Split of the magnitude term between T and R.
    r_min : float, optional
        Distance floor [m] (default: the 10 % quantile of the distances from a distinct
        position to its nearest distinct neighbour,
        ``labquake.catalog.cluster.default_r_min_map``).
    leaf_size : int, default 32
        Events per leaf of the k-d tree (speed only).
    brute_force : bool, default False
        Use the O(N²) numba search (same result, bit for bit).

    Returns
    -------
    parent, eta, T, R :
        As :func:`nearest_neighbours` (η in s m^d_f).
    """
    distance = "epicentral" if depth is None else "hypocentral"
    t = np.ascontiguousarray(t, dtype=np.float64)
    n = t.shape[0]
    m = np.ascontiguousarray(magnitude, dtype=np.float64)
    lat_deg = _check_map("latitude", latitude, distance)
    lon_deg = _check_map("longitude", longitude, distance)
    dep = None if depth is None else _check_map("depth", depth, distance)
    for name, arr in (("latitude", lat_deg), ("longitude", lon_deg), ("magnitude", m)) + (
        (("depth", dep),) if dep is not None else ()
    ):
        if arr.shape != (n,):
            raise ValueError(
                f"nearest_neighbours_map: {name} has shape {arr.shape}; expected ({n},)"
            )
    b = _positive("b", b, allow_zero=True)
    d_f = _positive("d_f", D_F_DEFAULTS[distance] if d_f is None else d_f)
    q = float(q)
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"cluster_events: q={q!r}; expected 0 <= q <= 1")
    if r_min is None:
        r_min = default_r_min_map(lat_deg, lon_deg, dep)
    r_min = _positive("r_min", r_min, allow_zero=True)
    leaf_size = int(leaf_size)
    if leaf_size < 1:
        raise ValueError(f"cluster_events: leaf_size={leaf_size!r}; expected >= 1")
    lat, coslat, lon, rad = _map_arrays(lat_deg, lon_deg, dep)
    hypo = dep is not None
    order = np.argsort(t, kind="stable")
    args = (t[order], lat[order], coslat[order], lon[order], rad[order], m[order], hypo)
    if brute_force:
        par_s, log_eta_s = _mk.nearest_neighbour_map_brute(*args, d_f, b, r_min)
    else:
        par_s, log_eta_s = _mk.nearest_neighbour_map_tree(*args, d_f, b, r_min, leaf_size)
    parent = np.full(n, -1, np.int64)
    has = par_s >= 0
    parent[order[has]] = order[par_s[has]]
    log_eta = np.full(n, np.nan)
    log_eta[order[has]] = log_eta_s[has]
    pm = np.where(parent >= 0, m[np.maximum(parent, 0)], np.nan)
    dt = np.where(parent >= 0, t - t[np.maximum(parent, 0)], np.nan)
    with np.errstate(divide="ignore", invalid="ignore"):
        log_t = np.log10(dt) - q * b * pm
    log_r = log_eta - log_t
    return parent, 10.0**log_eta, 10.0**log_t, 10.0**log_r


def _roles(head, magnitude, t):
    """Mainshock (largest, earliest on ties) and roles of the families given by ``head``."""
    n = head.shape[0]
    role = np.full(n, "isolated", dtype=object)
    family_id = np.empty(n, np.int64)
    mainshock = np.arange(n)
    if n == 0:
        return family_id, role, mainshock
    # families numbered in the order of their first event in time
    order = np.lexsort((np.arange(n), t))
    _, inverse = np.unique(head, return_inverse=True)
    first = np.full(inverse.max() + 1, n, np.int64)
    np.minimum.at(first, inverse[order], np.arange(n))
    number = np.empty_like(first)
    number[np.argsort(first, kind="stable")] = np.arange(first.size)
    family_id[:] = number[inverse]
    size = np.bincount(family_id)
    # largest magnitude, then earliest time, then lowest row: sort and take the first
    by = np.lexsort((np.arange(n), t, -magnitude, family_id))
    fam_sorted = family_id[by]
    starts = np.flatnonzero(np.r_[True, fam_sorted[1:] != fam_sorted[:-1]])
    main_of_family = by[starts]
    mainshock = main_of_family[family_id]
    multi = size[family_id] > 1
    t_main = t[mainshock]
    role[multi & (t < t_main)] = "foreshock"
    role[multi & (t >= t_main)] = "aftershock"
    role[multi & (np.arange(n) == mainshock)] = "mainshock"
    return family_id, role, mainshock


def window_clusters(
    t,
    x,
    magnitude,
    *,
    lo=None,
    hi=None,
    window_time,
    window_space,
    window_magnitude,
    time_exponent=0.5,
    space_exponent=0.5,
    foreshock_fraction=1.0,
    latitude=None,
    longitude=None,
    depth=None,
):
    """Families from magnitude-dependent space–time windows around the largest events.

    An event of magnitude m, taken in decreasing order of magnitude and not yet in a
    family, collects every unassigned event within ``[t - f T(m), t + T(m)]`` and within
    ``L(m)`` of its source, with

    .. math::

        T(m) = T_0\\, 10^{a_T (m - m_0)}, \\qquad L(m) = L_0\\, 10^{a_L (m - m_0)} .

    Parameters
    ----------
    t, x, magnitude : array_like of shape (n,)
        Times [s], hypocentres [m], magnitudes.
    lo, hi : array_like of shape (n,), optional
        Source intervals [m] (rupture-edge distance); default ``x``.
    window_time : float
        T_0 [s], the time window after an event of magnitude ``window_magnitude``.
    window_space : float
        L_0 [m], the distance window of an event of magnitude ``window_magnitude``.
    window_magnitude : float
        m_0, the magnitude at which the windows are T_0 and L_0.
    time_exponent, space_exponent : float, default 0.5
        a_T and a_L.
    foreshock_fraction : float, default 1.0
        f, the window before the event as a fraction of T(m).
    latitude, longitude, depth : array_like of shape (n,), optional
        Map positions [degrees, degrees, m below sea level]: with them (``x`` then
        ignored, may be None) L(m) is a great-circle epicentral distance, or a
        hypocentral one with ``depth`` (as :func:`nearest_neighbours_map`).

    Returns
    -------
    head : ndarray of int64, shape (n,)
        Row index of the family's mainshock (itself for mainshocks and isolated events).
    """
    t = np.ascontiguousarray(t, dtype=np.float64)
    on_map = latitude is not None or longitude is not None
    if on_map:
        distance = "epicentral" if depth is None else "hypocentral"
        geo = _map_arrays(
            _check_map("latitude", latitude, distance),
            _check_map("longitude", longitude, distance),
            None if depth is None else _check_map("depth", depth, distance),
        )
    else:
        x = np.ascontiguousarray(x, dtype=np.float64)
        lo = x if lo is None else np.ascontiguousarray(lo, dtype=np.float64)
        hi = x if hi is None else np.ascontiguousarray(hi, dtype=np.float64)
    m = np.ascontiguousarray(magnitude, dtype=np.float64)
    window_time = _positive("window_time", window_time)
    window_space = _positive("window_space", window_space, allow_zero=True)
    window_magnitude = float(window_magnitude)
    if not np.isfinite(window_magnitude):
        raise ValueError(f"cluster_events: window_magnitude={window_magnitude!r}; expected finite")
    foreshock_fraction = _positive("foreshock_fraction", foreshock_fraction, allow_zero=True)
    order_t = np.argsort(t, kind="stable")
    ts, ms = t[order_t], m[order_t]
    after = window_time * 10.0 ** (float(time_exponent) * (ms - window_magnitude))
    space = window_space * 10.0 ** (float(space_exponent) * (ms - window_magnitude))
    before = foreshock_fraction * after
    # decreasing magnitude, then earlier first
    visit = np.lexsort((np.arange(ts.size), -ms)).astype(np.int64)
    if on_map:
        lat, coslat, lon, rad = (a[order_t] for a in geo)
        head_s = _mk.window_families_map(
            ts, lat, coslat, lon, rad, depth is not None, visit, after, before, space
        )
    else:
        head_s = _k.window_families(
            ts, x[order_t], lo[order_t], hi[order_t], ms, visit, after, before, space, 0.0
        )
    head = np.empty(t.size, np.int64)
    head[order_t] = order_t[head_s]
    return head


def _randomized_log_eta(t, x, lo, hi, m, *, b, d_f, r_min, leaf_size, seed=RANDOM_SEED):
    """``k -> list of k arrays``: log10 η of the links of time-randomized copies.

    Each copy keeps every event's position, source interval and magnitude and draws its
    time uniformly over ``[min t, max t]`` (Zaliapin & Ben-Zion 2020): the same events
    without triggering.  The events are put in a canonical order (time, position,
    magnitude, source) before the times are drawn, so the copies do not depend on the
    row order of the table.
    """

    def draw(k):
        canon = np.lexsort((hi, lo, m, x, t))
        xs, los, his, ms = x[canon], lo[canon], hi[canon], m[canon]
        t0, span = float(t.min()), float(t.max() - t.min())
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(k):
            ts = t0 + span * rng.random(t.size)
            o = np.argsort(ts, kind="stable")
            par, log_eta = _k.nearest_neighbour_tree(
                ts[o], xs[o], los[o], his[o], ms[o], d_f, b, r_min, leaf_size
            )
            out.append(log_eta[par >= 0])
        return out

    return draw


def _randomized_map_log_eta(t, lat, coslat, lon, rad, m, hypo, *, b, d_f, r_min, leaf_size,
                            seed=RANDOM_SEED):  # fmt: skip
    """:func:`_randomized_log_eta` for map positions (radians, cos latitude, radius)."""

    def draw(k):
        canon = np.lexsort((rad, lon, lat, m, t))
        la, cl, lo, ra, ms = lat[canon], coslat[canon], lon[canon], rad[canon], m[canon]
        t0, span = float(t.min()), float(t.max() - t.min())
        rng = np.random.default_rng(seed)
        out = []
        for _ in range(k):
            ts = t0 + span * rng.random(t.size)
            o = np.argsort(ts, kind="stable")
            par, log_eta = _mk.nearest_neighbour_map_tree(
                ts[o], la[o], cl[o], lo[o], ra[o], ms[o], hypo, d_f, b, r_min, leaf_size
            )
            out.append(log_eta[par >= 0])
        return out

    return draw


def cluster_events(
    events: pd.DataFrame,
    *,
    method: str = "nearest-neighbour",
    eta0: float | None = None,
    b: float = 1.0,
    d_f: float | None = None,
    q: float = 0.5,
    distance: str = "auto",
    r_min: float | None = None,
    threshold_rule: str = "antimode",
    fallback_nsigma: float = 2.0,
    min_weight: float = 0.02,
    leaf_size: int = 32,
    threshold_method: str = "auto",
    threshold_rule_2d: str | None = None,
    **window_options,
) -> pd.DataFrame:
    """Group a catalogue into families and give every event its role.

    Parameters
    ----------
    events : pandas.DataFrame
        Catalogue with at least ``t_hypo`` [s], ``magnitude`` and the positions of the
        distance: ``x_hypo`` [m] (``x_min``/``x_max`` for ``distance="rupture"``), or
        ``latitude``/``longitude`` [degrees] (and ``depth`` [m below sea level] for
        ``distance="hypocentral"``), the columns of
        :func:`~labquake.catalog.read_quakeml`; ``event_id`` (default: row number) names
        parents.
    method : {"nearest-neighbour", "window"}
        Zaliapin–Ben-Zion nearest-neighbour trees, or magnitude-dependent space–time
        windows (:func:`window_clusters`; needs ``window_time``, ``window_space`` and
        ``window_magnitude``, accepts ``time_exponent``, ``space_exponent`` and
        ``foreshock_fraction``).
    eta0 : float, optional
        Threshold η0 [s m^d_f]; default: estimated from the data as ``threshold_method``
        says.  See ``docs/families.md``.
    b, q : float
        b-value and T/R split of η (defaults 1, 0.5).
    d_f : float, optional
        Fractal dimension of the positions; default by distance
        (``labquake.catalog.cluster.D_F_DEFAULTS``): 1 along the fault, 1.6 epicentral
        (Zaliapin & Ben-Zion 2013), 2.2 hypocentral (Kagan 2007, the correlation dimension
        of shallow hypocentres).
    distance : {"auto", "hypocentre", "rupture", "epicentral", "hypocentral"}
        ``"hypocentre"``: along the fault between the ``x_hypo``; ``"rupture"``: from
        the child's hypocentre to the parent's rupture ``[x_min, x_max]``;
        ``"epicentral"``: great-circle distance between the epicentres (haversine
        formula on a sphere of radius 6371 km); ``"hypocentral"``: straight-line distance
        between the hypocentres on that sphere, sqrt((ρ_i − ρ_j)² + 4 ρ_i ρ_j h) with
        ρ = 6371 km − depth and h the haversine of the central angle (the functions
        ``epicentral_distance`` and ``hypocentral_distance`` of
        ``labquake.catalog.cluster``).  ``"auto"`` (default, ``resolve_distance`` there):
        ``"epicentral"`` when the table has ``latitude`` and ``longitude`` columns, else
        ``"hypocentre"``.  The choice is in ``attrs["cluster_distance"]`` and
        ``attrs["cluster_d_f"]``.  Map positions must be finite, latitudes in [-90, 90],
        longitudes in [-180, 360] (else a ``ValueError`` naming the field, row and value).
    r_min : float, optional
        Distance floor [m] (default: along the fault, the median gap between distinct
        source positions, the station spacing for gridded hypocentres,
        ``labquake.catalog.cluster.default_r_min``; on the map, the 10 % quantile of the
        distances from a distinct position to its nearest distinct neighbour,
        ``labquake.catalog.cluster.default_r_min_map``).
    threshold_rule : {"antimode", "bayes"}
        Threshold between the 1-D mixture's means: density minimum (default) or equal
        posterior.
    fallback_nsigma, min_weight : float
        Threshold estimation options (``labquake.catalog._eta_threshold.estimate_eta0``).
    leaf_size : int
        Search-tree leaf size (speed only).
    threshold_method : {"auto", "mixture1d", "mixture2d"}
        How η0 is estimated when not given
        (``labquake.catalog._eta_threshold.estimate_eta0_auto``).  ``"auto"``
        (default): the 1-D mixture's antimode when log10 η has two clearly separated
        modes; otherwise, if the links are closer than in time-randomized copies of the
        catalogue, a 2-D Gaussian mixture in (log10 T, log10 R) with as many links below
        η0 as it assigns to the clustered mode; else the fallback μ − kσ.
        ``"mixture1d"``: the 1-D mixture with its fallback (the default before);
        ``"mixture2d"``: the 2-D mixture alone.  With map distances the 2-D mixture
        places η0 where the F1 expected under its posteriors is largest, and a clear
        1-D dip only says that the catalogue is clustered (``rule2d="expected-f1"``
        of ``labquake.catalog._eta_threshold.estimate_eta0_auto``; measured in
        ``docs/families.md``, "Families on the map").
    threshold_rule_2d : {"count", "expected-f1"}, optional
        Override of that choice (``rule2d`` of
        ``labquake.catalog._eta_threshold.estimate_eta0_auto``); default
        ``"expected-f1"`` with map distances, ``"count"`` along the fault.

    Returns
    -------
    pandas.DataFrame
        A copy of ``events`` (same rows, same order) plus ``family_id`` (0.. in order of
        each family's first event; every event belongs to one family, isolated events to
        their own), ``role`` (mainshock, foreshock, aftershock, isolated), ``parent_id``
        (event_id of the parent in the family tree, -1 for none), ``nearest_id`` (the
        nearest neighbour whatever η0, -1 for the first event) and ``eta``, ``T``, ``R``
        of the nearest-neighbour link (NaN where there is none or for the window method).
        ``attrs["clustering"]`` records the method, options and the threshold fit;
        ``attrs["cluster_distance"]`` the distance used (``"auto"`` resolved) and
        ``attrs["cluster_d_f"]`` its fractal dimension (None for the window method).
    """
    if not isinstance(events, pd.DataFrame):
        raise TypeError(
            f"cluster_events: events must be a pandas.DataFrame; got {type(events).__name__}"
        )
    if method not in _METHODS:
        raise ValueError(f"cluster_events: method={method!r}; expected one of {_METHODS}")
    if threshold_method not in THRESHOLD_METHODS:
        raise ValueError(
            f"cluster_events: threshold_method={threshold_method!r}; expected one of "
            f"{THRESHOLD_METHODS}"
        )
    if threshold_rule_2d is not None and threshold_rule_2d not in RULES_2D:
        raise ValueError(
            f"cluster_events: threshold_rule_2d={threshold_rule_2d!r}; expected one of {RULES_2D}"
        )
    unknown = set(window_options) - set(WINDOW_OPTIONS)
    if unknown:
        raise TypeError(f"cluster_events: unknown option(s) {sorted(unknown)}")
    # the ids name parents: one row each; the times and positions in seconds and metres
    events = in_schema_units(events, "cluster_events")
    check_rows(events, where="cluster_events: ")
    n = len(events)
    used = resolve_distance(events.columns, distance)
    on_map = used in MAP_DISTANCES
    t = _column(events, "t_hypo")
    m = _column(events, "magnitude")
    if on_map:
        latitude, longitude, depth = _map_positions(events, used)
        geo = _map_arrays(latitude, longitude, depth)
    else:
        x, lo, hi = _sources(events, used)
    d_f = D_F_DEFAULTS[used] if d_f is None else d_f
    ids = events["event_id"].to_numpy(dtype=np.int64) if "event_id" in events else np.arange(n)
    info: dict = {"method": method, "distance": used}
    if distance != used:
        info["distance_requested"] = distance
    if on_map:
        info["earth_radius"] = float(EARTH_RADIUS)
    nan = np.full(n, np.nan)
    nearest = np.full(n, -1, np.int64)
    eta = T = R = nan
    if method == "window":
        missing = {"window_time", "window_space", "window_magnitude"} - set(window_options)
        if missing:
            raise ValueError(
                f"cluster_events: method='window' needs {sorted(missing)} (lab-scale windows "
                "are not guessed)"
            )
        if on_map:
            head = window_clusters(
                t, None, m, latitude=latitude, longitude=longitude, depth=depth,
                **window_options,
            )  # fmt: skip
        else:
            head = window_clusters(t, x, m, lo=lo, hi=hi, **window_options)
        info.update({k: float(v) for k, v in window_options.items()})
        family_id, role, mainshock = _roles(head, m, t)
        parent = np.where(mainshock != np.arange(n), mainshock, -1)
    else:
        if window_options:
            raise TypeError(
                f"cluster_events: option(s) {sorted(window_options)} need method='window'"
            )
        if r_min is None:
            r_min = default_r_min_map(latitude, longitude, depth) if on_map else (
                default_r_min(0.5 * (lo + hi)))  # fmt: skip
        if on_map:
            par, eta, T, R = nearest_neighbours_map(
                t, latitude, longitude, m, depth=depth, b=b, d_f=d_f, q=q, r_min=r_min,
                leaf_size=leaf_size,
            )  # fmt: skip
        else:
            par, eta, T, R = nearest_neighbours(
                t, x, m, lo=lo, hi=hi, b=b, d_f=d_f, q=q, r_min=r_min, leaf_size=leaf_size
            )
        nearest = par
        has = par >= 0
        with np.errstate(divide="ignore"):  # eta = 0 when r = 0 and r_min = 0
            log_eta = np.log10(np.where(has, eta, 1.0))
        if eta0 is None:
            with np.errstate(divide="ignore"):
                log_t, log_r = np.log10(T), np.log10(R)
            search = dict(b=float(b), d_f=float(d_f), r_min=float(r_min), leaf_size=int(leaf_size))
            if on_map:
                randomized = _randomized_map_log_eta(t, *geo, m, depth is not None, **search)
            else:
                randomized = _randomized_log_eta(t, x, lo, hi, m, **search)
            fit = estimate_eta0_auto(
                log_eta[has],
                log_t[has],
                log_r[has],
                randomized,
                time=t[has],
                method=threshold_method,
                rule=threshold_rule,
                rule2d=threshold_rule_2d or ("expected-f1" if on_map else "count"),
                fallback_nsigma=fallback_nsigma,
                min_weight=min_weight,
            )
        else:
            eta0 = _positive("eta0", eta0)
            fit = {"method": "given", "log10_eta0": float(np.log10(eta0))}
        log_eta0 = fit["log10_eta0"]
        # eta = 0 (coincident hypocentres with r_min = 0) is the closest link there is
        linked = has & ((log_eta < log_eta0) | np.isneginf(log_eta))
        order = np.argsort(t, kind="stable")
        rank = np.empty(n, np.int64)
        rank[order] = np.arange(n)
        # trees in time order (parents earlier than children), then back to rows
        par_rank = np.where(has, rank[np.maximum(par, 0)], -1)[order]
        root_rank = _k.union_roots(par_rank, linked[order])
        head = np.empty(n, np.int64)
        head[order] = order[root_rank]
        family_id, role, mainshock = _roles(head, m, t)
        parent = np.where(linked, par, -1)
        info.update({"b": b, "d_f": float(d_f), "q": q, "r_min": float(r_min),
                     "eta0": 10.0**log_eta0})  # fmt: skip
        info["threshold_method"] = threshold_method if eta0 is None else "given"
        if eta0 is None:
            info["threshold_rule_2d"] = threshold_rule_2d or ("expected-f1" if on_map else "count")
        info["threshold"] = fit

    out = events.copy()
    out["family_id"] = family_id
    out["role"] = pd.array(role, dtype="str") if n else pd.array([], dtype="str")
    out["parent_id"] = np.where(parent >= 0, ids[np.maximum(parent, 0)], -1).astype(np.int64)
    out["nearest_id"] = np.where(nearest >= 0, ids[np.maximum(nearest, 0)], -1).astype(np.int64)
    out["eta"] = eta
    out["T"] = T
    out["R"] = R
    units = dict(events.attrs.get("units", {}) or column_units(events.columns))
    units.update(column_units(["family_id", "role", "parent_id"]))
    df_txt = f"{d_f:g}"
    units.update({"nearest_id": "1", "eta": f"s m^{df_txt}", "T": "s", "R": f"m^{df_txt}"})
    out.attrs = dict(events.attrs)
    out.attrs["units"] = units
    out.attrs["clustering"] = info
    out.attrs["cluster_distance"] = used
    out.attrs["cluster_d_f"] = None if method == "window" else float(d_f)
    return out
