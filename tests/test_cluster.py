"""Nearest-neighbour and window clustering: kernels against references, roles, recovery."""

import math

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from labquake.catalog import _cluster_kernels as K
from labquake.catalog._eta_threshold import estimate_eta0
from labquake.catalog.cluster import cluster_events, nearest_neighbours, window_clusters
from labquake.catalog.sequences import assignment_accuracy, family_sequence
from labquake.data_schema import ROLES, validate_catalog

TRUTH = ["family_id", "role", "parent_id"]


def nn_python(t, x, lo, hi, m, df, b, r_min):
    """Obvious O(N²) pure-Python parent search (same expression order as the kernels)."""
    n = len(t)
    parent, log_eta = [-1] * n, [math.inf] * n
    for j in range(n):
        for i in range(n):
            dt = t[j] - t[i]
            if not dt > 0:
                continue
            r = max(lo[i] - x[j], x[j] - hi[i], 0.0)
            r = max(r, r_min)
            log_r = math.log10(r) if r > 0 else -math.inf
            le = math.log10(dt) + df * log_r - b * m[i]
            if le < log_eta[j] or (le == log_eta[j] and parent[j] < 0):
                parent[j], log_eta[j] = i, le
    return np.array(parent), np.array(log_eta)


def random_catalogue(rng, n, grid=None, ties=False, rupture=False):
    t = np.sort(rng.uniform(0, 1.0, n))
    if ties:
        t = np.round(t * 20) / 20  # many equal times
    x = rng.uniform(0, 0.01, n)
    if grid:
        x = np.round(x / grid) * grid
    m = rng.uniform(-8.5, -7.0, n)
    if ties:
        m = np.round(m, 1)
    if rupture:
        half = 10.0 ** (0.75 * m + 2.3) * rng.uniform(0.2, 1.0, n)
        return t, x, x - half, x + half * rng.uniform(0.5, 1.5, n), m
    return t, x, x.copy(), x.copy(), m


@pytest.mark.parametrize(
    "grid, ties, rupture, r_min, leaf",
    [
        (None, False, False, 1e-6, 32),
        (None, False, False, 0.0, 1),
        (2e-4, False, False, 2e-4, 4),  # gridded hypocentres: many r = 0, floored
        (2e-4, True, False, 1e-4, 3),  # equal times and magnitudes: tie-breaking
        (None, False, True, 1e-5, 8),  # rupture-edge distance
        (5e-4, True, True, 0.0, 2),  # r = 0 with no floor: log10 eta = -inf
    ],
)
def test_tree_kernel_equals_brute_force_and_python(grid, ties, rupture, r_min, leaf):
    rng = np.random.default_rng(11)
    t, x, lo, hi, m = random_catalogue(rng, 300, grid, ties, rupture)
    p_tree, le_tree = K.nearest_neighbour_tree(t, x, lo, hi, m, 1.3, 0.9, r_min, leaf)
    p_brute, le_brute = K.nearest_neighbour_brute(t, x, lo, hi, m, 1.3, 0.9, r_min)
    p_py, le_py = nn_python(t, x, lo, hi, m, 1.3, 0.9, r_min)
    np.testing.assert_array_equal(p_tree, p_brute)
    np.testing.assert_array_equal(le_tree, le_brute)  # bit for bit
    np.testing.assert_array_equal(p_brute, p_py)
    np.testing.assert_allclose(le_brute, le_py, rtol=1e-14, atol=0)
    assert np.all(p_tree < np.arange(t.size))  # parents are earlier rows
    earlier = t[np.maximum(p_tree, 0)] < t
    assert np.all(earlier[p_tree >= 0])


@settings(max_examples=60, deadline=None)
@given(
    n=st.integers(0, 60),
    seed=st.integers(0, 2**32 - 1),
    leaf=st.integers(1, 9),
    grid=st.sampled_from([None, 1e-3]),
)
def test_tree_kernel_property(n, seed, leaf, grid):
    rng = np.random.default_rng(seed)
    t, x, lo, hi, m = random_catalogue(rng, n, grid, ties=bool(seed % 2))
    a = K.nearest_neighbour_tree(t, x, lo, hi, m, 1.0, 1.0, 1e-4, leaf)
    b = K.nearest_neighbour_brute(t, x, lo, hi, m, 1.0, 1.0, 1e-4)
    np.testing.assert_array_equal(a[0], b[0])
    np.testing.assert_array_equal(a[1], b[1])


def test_components_match_definition():
    rng = np.random.default_rng(3)
    t, x, _, _, m = random_catalogue(rng, 200)
    perm = rng.permutation(t.size)  # any input order
    t, x, m = t[perm], x[perm], m[perm]
    b, df, q, r_min = 0.8, 1.2, 0.3, 1e-6
    parent, eta, T, R = nearest_neighbours(t, x, m, b=b, d_f=df, q=q, r_min=r_min)
    first = np.argmin(t)
    assert parent[first] == -1 and np.isnan(eta[first]) and np.isnan(T[first])
    ok = parent >= 0
    assert ok.sum() == t.size - 1
    p = parent[ok]
    dt = t[ok] - t[p]
    r = np.maximum(np.abs(x[ok] - x[p]), r_min)
    np.testing.assert_allclose(eta[ok], dt * r**df * 10 ** (-b * m[p]), rtol=1e-12)
    np.testing.assert_allclose(T[ok], dt * 10 ** (-q * b * m[p]), rtol=1e-12)
    np.testing.assert_allclose(R[ok], r**df * 10 ** (-(1 - q) * b * m[p]), rtol=1e-12)
    # brute-force minimum over all earlier events
    for j in np.flatnonzero(ok)[:40]:
        earlier = t < t[j]
        cand = (t[j] - t[earlier]) * np.maximum(np.abs(x[j] - x[earlier]), r_min) ** df
        cand = cand * 10 ** (-b * m[earlier])
        assert eta[j] == pytest.approx(cand.min(), rel=1e-12)


def tiny_catalogue():
    # two families far apart on the fault plus one isolated event
    rows = [
        # t_hypo, x_hypo, magnitude
        (0.000, 0.0010, -8.0),  # 0 foreshock of 1
        (0.001, 0.0010, -7.0),  # 1 mainshock
        (0.0011, 0.0011, -8.2),  # 2 aftershock
        (0.0013, 0.0009, -8.1),  # 3 aftershock
        (0.300, 0.0150, -7.5),  # 4 isolated
        (0.600, 0.0080, -7.2),  # 5 mainshock
        (0.6001, 0.0081, -8.3),  # 6 aftershock
    ]
    df = pd.DataFrame(rows, columns=["t_hypo", "x_hypo", "magnitude"])
    df.insert(0, "event_id", np.arange(len(df)))
    return df


def test_roles_on_hand_built_catalogue():
    out = cluster_events(tiny_catalogue(), eta0=1e3, r_min=1e-5)
    assert list(out["role"]) == [
        "foreshock",
        "mainshock",
        "aftershock",
        "aftershock",
        "isolated",
        "mainshock",
        "aftershock",
    ]
    assert list(out["family_id"]) == [0, 0, 0, 0, 1, 2, 2]
    assert list(out["parent_id"]) == [-1, 0, 1, 1, -1, -1, 5]
    assert out["nearest_id"].iloc[0] == -1 and (out["nearest_id"].iloc[1:] >= 0).all()
    assert set(out["role"]) <= set(ROLES)
    # tree parents link exactly the events whose eta is below eta0
    linked = out["parent_id"] >= 0
    assert np.array_equal(linked, out["eta"].fillna(np.inf) < 1e3)


def test_given_threshold_links_exactly_below():
    ev = family_sequence(60, seed=5).drop(columns=TRUTH)
    for eta0 in (1.0, 30.0, 1e3):
        out = cluster_events(ev, eta0=eta0)
        below = out["eta"].to_numpy() < eta0
        assert np.array_equal(out["parent_id"].to_numpy() >= 0, below)
        np.testing.assert_array_equal(
            out["parent_id"].to_numpy()[below], out["nearest_id"].to_numpy()[below]
        )
        # every family has exactly one mainshock or is one isolated event
        for _, g in out.groupby("family_id"):
            roles = list(g["role"])
            if len(g) == 1:
                assert roles == ["isolated"]
            else:
                assert roles.count("mainshock") == 1
                main = g[g["role"] == "mainshock"].iloc[0]
                assert main["magnitude"] == g["magnitude"].max()
                assert (g.loc[g["role"] == "foreshock", "t_hypo"] < main["t_hypo"]).all()
                assert (g.loc[g["role"] == "aftershock", "t_hypo"] >= main["t_hypo"]).all()


def test_output_schema_and_row_order():
    ev = family_sequence(40, seed=1)
    out = cluster_events(ev.drop(columns=TRUTH))
    validate_catalog(out, families=True)
    assert len(out) == len(ev)
    np.testing.assert_array_equal(out["event_id"], ev["event_id"])
    for c in ("family_id", "parent_id", "nearest_id"):
        assert out[c].dtype == np.int64
    assert out.attrs["units"]["eta"] == "s m^1"
    info = out.attrs["clustering"]
    assert info["method"] == "nearest-neighbour" and info["threshold"]["method"] == "mixture"


@pytest.mark.parametrize("distance", ["hypocentre", "rupture"])
def test_recovers_synthetic_families(distance):
    """Default settings assign >= 90 % of events to the right family and role."""
    correct = total = 0
    for seed in range(6):
        ev = family_sequence(seed=seed)
        out = cluster_events(ev.drop(columns=TRUTH), distance=distance)
        acc = assignment_accuracy(out, ev)
        assert acc >= 0.85, (seed, acc)
        correct += acc * len(ev)
        total += len(ev)
    assert correct / total >= 0.90


def test_gridded_hypocentres_use_station_spacing_floor():
    ev = family_sequence(seed=2, station_spacing=1e-4)
    out = cluster_events(ev.drop(columns=TRUTH))
    assert out.attrs["clustering"]["r_min"] == pytest.approx(1e-4, rel=1e-9)
    assert assignment_accuracy(out, ev) >= 0.88


@pytest.mark.parametrize("scale", [1e3, 1e-2])
def test_independent_of_length_unit(scale):
    """Same families with the fault in mm (or in hm): eta scales, eta0 follows."""
    ev = family_sequence(seed=3).drop(columns=TRUTH)
    scaled = ev.copy()
    for c in ("x_hypo", "x_min", "x_max", "extent"):
        scaled[c] = ev[c] * scale
    a = cluster_events(ev)
    b = cluster_events(scaled)
    for c in ("family_id", "role", "parent_id", "nearest_id"):
        np.testing.assert_array_equal(a[c].to_numpy(), b[c].to_numpy())
    assert b.attrs["clustering"]["eta0"] == pytest.approx(
        a.attrs["clustering"]["eta0"] * scale, rel=1e-6
    )


def test_time_shift_and_row_permutation_invariance():
    ev = family_sequence(seed=4).drop(columns=TRUTH)
    a = cluster_events(ev)
    shifted = ev.copy()
    shifted["t_hypo"] = ev["t_hypo"] + 3.0
    b = cluster_events(shifted)
    np.testing.assert_array_equal(a["parent_id"], b["parent_id"])
    np.testing.assert_array_equal(a["role"], b["role"])
    perm = np.random.default_rng(0).permutation(len(ev))
    c = cluster_events(ev.iloc[perm])
    for col in ("parent_id", "role", "nearest_id"):
        np.testing.assert_array_equal(a[col].to_numpy()[perm], c[col].to_numpy())


def test_threshold_mixture_recovers_known_antimode_and_bayes_boundary():
    rng = np.random.default_rng(7)
    y = np.r_[rng.normal(-2.0, 0.8, 6000), rng.normal(2.0, 0.6, 4000)]
    from scipy.optimize import brentq, minimize_scalar
    from scipy.stats import norm

    def dens(v):
        return 0.6 * norm.pdf(v, -2, 0.8) + 0.4 * norm.pdf(v, 2, 0.6)

    anti = minimize_scalar(dens, bounds=(-2, 2), method="bounded").x
    bayes = brentq(
        lambda v: np.log(0.6 * norm.pdf(v, -2, 0.8)) - np.log(0.4 * norm.pdf(v, 2, 0.6)), -2, 2
    )
    fit_a = estimate_eta0(y)
    fit_b = estimate_eta0(y, rule="bayes")
    assert fit_a["method"] == "mixture"
    np.testing.assert_allclose(fit_a["means"], [-2, 2], atol=0.05)
    np.testing.assert_allclose(fit_a["sigmas"], [0.8, 0.6], atol=0.05)
    # sampling error of the fitted parameters moves the boundaries by a few hundredths
    assert fit_a["log10_eta0"] == pytest.approx(anti, abs=0.05)
    assert fit_b["log10_eta0"] == pytest.approx(bayes, abs=0.05)


def test_threshold_fallback_when_unimodal():
    rng = np.random.default_rng(8)
    y = rng.normal(1.0, 0.5, 5000)
    fit = estimate_eta0(y, fallback_nsigma=2.0)
    assert fit["method"] == "fallback" and fit["reason"]
    assert fit["log10_eta0"] == pytest.approx(y.mean() - 2 * y.std(), rel=1e-12)
    few = estimate_eta0(y[:5])
    assert few["method"] == "fallback" and "only 5 links" in few["reason"]
    # a pure Poisson catalogue (no families) therefore keeps most events isolated
    rng = np.random.default_rng(9)
    n = 400
    ev = pd.DataFrame(
        {
            "t_hypo": np.sort(rng.uniform(0, 1, n)),
            "x_hypo": rng.uniform(0, 0.016, n),
            "magnitude": -8.5 - np.log10(rng.random(n)),
        }
    )
    out = cluster_events(ev)
    assert (out["role"] == "isolated").mean() > 0.9


def window_python(t, x, m, t0, l0, m0, at, al, f):
    n = len(t)
    head = [-1] * n
    for c in sorted(range(n), key=lambda k: (-m[k], t[k], k)):
        if head[c] >= 0:
            continue
        head[c] = c
        tw = t0 * 10 ** (at * (m[c] - m0))
        lw = l0 * 10 ** (al * (m[c] - m0))
        for i in range(n):
            if head[i] < 0 and t[c] - f * tw <= t[i] <= t[c] + tw and abs(x[i] - x[c]) <= lw:
                head[i] = c
    return np.array(head)


def test_window_method_equals_reference():
    rng = np.random.default_rng(12)
    n = 400
    t = rng.uniform(0, 1, n)
    x = rng.uniform(0, 0.016, n)
    m = np.round(rng.uniform(-8.5, -7, n), 2)
    opts = dict(window_time=0.01, window_space=0.002, window_magnitude=-7.0)
    head = window_clusters(t, x, m, **opts, foreshock_fraction=0.5)
    ref = window_python(t, x, m, 0.01, 0.002, -7.0, 0.5, 0.5, 0.5)
    np.testing.assert_array_equal(head, ref)
    ev = pd.DataFrame({"t_hypo": t, "x_hypo": x, "magnitude": m})
    out = cluster_events(ev, method="window", **opts, foreshock_fraction=0.5)
    rows = np.arange(n)
    main = head == rows
    multi = np.bincount(head, minlength=n)[head] > 1
    np.testing.assert_array_equal(out["role"] == "mainshock", main & multi)
    np.testing.assert_array_equal(out["role"] == "isolated", ~multi)
    np.testing.assert_array_equal(out["parent_id"].to_numpy(), np.where(main, -1, head))
    assert out["eta"].isna().all()


def test_window_method_on_synthetic_families():
    ev = family_sequence(seed=0)
    out = cluster_events(
        ev.drop(columns=TRUTH),
        method="window",
        window_time=2e-3,
        window_space=4e-3,
        window_magnitude=-7.0,
        space_exponent=0.75,
    )
    assert assignment_accuracy(out, ev) >= 0.85


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(method="kmeans"), "method='kmeans'"),
        (dict(distance="epicentre"), "distance='epicentre'"),
        (dict(b=-1.0), "b=-1.0"),
        (dict(d_f=0.0), "d_f=0.0"),
        (dict(q=1.5), "q=1.5"),
        (dict(eta0=-3.0), "eta0=-3.0"),
        (dict(r_min=float("nan")), "r_min=nan"),
        (dict(method="window", window_time=1e-3), "window_magnitude"),
        (dict(window_time=1e-3), "need method='window'"),
        (dict(threshold_rule="median"), "rule='median'"),
    ],
)
def test_bad_options_are_named(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        cluster_events(tiny_catalogue(), **kwargs)


def test_bad_input_is_named():
    ev = tiny_catalogue()
    with pytest.raises(ValueError, match="no column 'magnitude'"):
        cluster_events(ev.drop(columns="magnitude"))
    bad = ev.copy()
    bad.loc[3, "x_hypo"] = np.nan
    with pytest.raises(ValueError, match=r"^cluster_events: event_id 3: 'x_hypo' is nan; "
                                         r"expected a finite value"):  # fmt: skip
        cluster_events(bad)
    with pytest.raises(ValueError, match="no column 'x_min'"):
        cluster_events(ev, distance="rupture")
    with pytest.raises(TypeError, match="unknown option"):
        cluster_events(ev, window_tme=1.0)


def test_empty_and_single_event():
    ev = tiny_catalogue()
    out0 = cluster_events(ev.iloc[:0])
    assert len(out0) == 0 and "role" in out0
    out1 = cluster_events(ev.iloc[:1])
    assert list(out1["role"]) == ["isolated"] and list(out1["parent_id"]) == [-1]


def test_same_parents_as_bruces():
    bruces_common = pytest.importorskip("bruces._common")
    rng = np.random.default_rng(21)
    n = 2000
    t = np.sort(rng.uniform(0, 10.0, n))
    x = rng.uniform(0, 16.0, n)
    m = rng.uniform(-1, 1.5, n)
    zeros = np.zeros(n)
    # bruces: log10 T = log10 t - w m / 2, log10 R = d log10 r - w m / 2
    T, R = bruces_common.time_space_distances_catalog(t, x, zeros, zeros, m, 1.0, 1.0, False)
    parent, eta, Tm, _ = nearest_neighbours(t, x, m, b=1.0, d_f=1.0, q=0.5, r_min=0.0)
    ok = parent >= 0
    np.testing.assert_array_equal(ok, np.isfinite(T))
    # bruces computes in fast-math (approximate log10); agreement to ~1e-12 in log10 eta
    np.testing.assert_allclose(np.log10(eta[ok]), (T + R)[ok], rtol=0, atol=1e-9)
    np.testing.assert_allclose(np.log10(Tm[ok]), T[ok], rtol=0, atol=1e-9)
    # the value pins down the parent: recompute bruces' choice by brute force
    p_brute, _ = K.nearest_neighbour_brute(t, x, x, x, m, 1.0, 1.0, 0.0)
    np.testing.assert_array_equal(parent, p_brute)


def test_coincident_events_without_floor_link_first():
    """r = 0 with r_min = 0 gives eta = 0: such events are linked whatever eta0 is."""
    ev = pd.DataFrame(
        {
            "t_hypo": [0.0, 0.1, 0.2, 0.5],
            "x_hypo": [1e-3, 1e-3, 2e-3, 1e-3],
            "magnitude": [-7.0, -8.0, -8.0, -7.5],
        }
    )
    out = cluster_events(ev, r_min=0.0, eta0=1e-30)
    assert list(out["eta"]) == [pytest.approx(np.nan, nan_ok=True), 0.0, out["eta"][2], 0.0]
    assert list(out["parent_id"]) == [-1, 0, -1, 0]
    assert list(out["role"]) == ["mainshock", "aftershock", "isolated", "aftershock"]


def test_coincident_hypocentres_without_a_distance_floor_are_linked():
    # r_min = 0: eta = 0 for events at the same place, the closest possible link
    ev = pd.DataFrame(
        {
            "t_hypo": [0.0, 1e-6, 2e-6, 3e-6, 1.0],
            "x_hypo": [0.0, 0.0, 0.0, 0.0, 5e-3],
            "magnitude": [-6.0, -7.0, -7.0, -7.0, -7.0],
        }
    )
    for eta0 in (1e-3, None):  # a given threshold, and one estimated from the data
        out = cluster_events(ev, r_min=0.0, eta0=eta0)
        assert out["parent_id"].tolist()[:4] == [-1, 0, 0, 0]
        assert out["role"].tolist()[:4] == ["mainshock", "aftershock", "aftershock", "aftershock"]
    # all links at eta = 0: no finite eta to fit a threshold on, still one family
    out = cluster_events(ev.iloc[:4], r_min=0.0)
    assert out["family_id"].nunique() == 1 and (out["role"] == "mainshock").sum() == 1


@pytest.mark.parametrize("k", [-3.0, float("nan")])
def test_a_negative_fallback_nsigma_is_refused(k):
    """A fallback threshold above the mean of log10 eta would cluster most pairs."""
    with pytest.raises(ValueError, match=r"fallback_nsigma=.*; expected k >= 0"):
        estimate_eta0(np.random.default_rng(0).normal(size=50), fallback_nsigma=k)
