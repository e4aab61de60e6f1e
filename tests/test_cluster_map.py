"""Families in map coordinates: great-circle and hypocentral distances, the k-d tree search
against its references, the automatic choice of the distance and its record, the errors,
the ETAS generator on the map and the default threshold on it (docs/families.md,
"Families on the map")."""

import argparse
import math

import numpy as np
import pandas as pd
import pytest
from obspy.geodetics import gps2dist_azimuth, locations2degrees
from scipy import stats

from labquake.catalog import _cluster_map_kernels as mk
from labquake.catalog import _eta_threshold as th
from labquake.catalog._cli_families import add_cluster_parser
from labquake.catalog.cluster import (
    EARTH_RADIUS,
    cluster_events,
    default_r_min_map,
    epicentral_distance,
    hypocentral_distance,
    nearest_neighbours_map,
    window_clusters,
)
from labquake.catalog.sequences import (
    ETAS_MAP_SETS,
    SWISS_RECTANGLE,
    YEAR,
    best_triggered_f1,
    etas_sequence_map,
    family_sequence,
    triggered_f1,
)
from labquake.data_schema import write_catalog

TRUTH = ["family_id", "role", "parent_id", "generation"]
DEG = 2.0 * math.pi * EARTH_RADIUS / 360.0  # one degree of arc on the sphere [m]


def map_catalogue(seed, n=200, depth=True):
    rng = np.random.default_rng(seed)
    ev = pd.DataFrame(
        {
            "t_hypo": np.sort(rng.uniform(0.0, 1e7, n)),
            "latitude": rng.uniform(45.8, 47.8, n),
            "longitude": rng.uniform(5.9, 10.5, n),
            "magnitude": 2.0 - np.log10(rng.random(n)),
        }
    )
    if depth:
        ev["depth"] = rng.uniform(0.0, 20e3, n)
    return ev


# --- distances -------------------------------------------------------------------------


def test_great_circle_distances_of_known_arcs():
    quarter = math.pi / 2.0 * EARTH_RADIUS
    assert epicentral_distance(0.0, 0.0, 90.0, 0.0) == pytest.approx(quarter, rel=1e-15)
    assert epicentral_distance(0.0, 0.0, 0.0, 1.0) == pytest.approx(DEG, rel=1e-14)
    assert epicentral_distance(0.0, 0.0, 0.0, 180.0) == pytest.approx(2 * quarter, rel=1e-15)
    # across the antimeridian and with longitudes in [0, 360): the same points
    assert epicentral_distance(10.0, 179.5, 10.0, -179.5) == pytest.approx(
        epicentral_distance(10.0, 179.5, 10.0, 180.5), rel=1e-12
    )
    assert epicentral_distance(10.0, -179.5, 10.0, 180.5) == pytest.approx(0.0, abs=1e-6)
    # one metre is resolved (no cancellation of 1 - cos)
    assert epicentral_distance(46.0, 8.0, 46.0 + 1.0 / DEG, 8.0) == pytest.approx(1.0, rel=1e-9)


def test_great_circle_against_obspy():
    rng = np.random.default_rng(0)
    lat1, lat2 = rng.uniform(-80, 80, (2, 200))
    lon1, lon2 = rng.uniform(-180, 180, (2, 200))
    ours = epicentral_distance(lat1, lon1, lat2, lon2)
    # ObsPy's spherical great circle in degrees, times the arc of one degree of this
    # sphere: the same formula up to rounding
    deg = np.array([locations2degrees(*a) for a in zip(lat1, lon1, lat2, lon2, strict=True)])
    np.testing.assert_allclose(ours, deg * DEG, rtol=1e-9)
    # the WGS84 geodesic (geographiclib): a sphere of the mean radius is within about
    # 0.56 % of it (flattening 1/298.257: the radius of curvature varies by ±0.34 % about
    # the mean, the meridian one by 0.67 % pole to equator), never further
    geo = np.array([gps2dist_azimuth(*a)[0] for a in zip(lat1, lon1, lat2, lon2, strict=True)])
    rel = np.abs(ours / geo - 1.0)
    assert rel.max() < 0.006 and rel.mean() < 0.003


def test_hypocentral_distance_is_the_straight_line():
    rng = np.random.default_rng(1)
    lat1, lat2 = rng.uniform(-80, 80, (2, 300))
    lon1, lon2 = rng.uniform(-180, 180, (2, 300))
    z1, z2 = rng.uniform(0.0, 700e3, (2, 300))

    def xyz(lat, lon, z):
        p, la, r = np.deg2rad(lat), np.deg2rad(lon), EARTH_RADIUS - z
        return np.c_[r * np.cos(p) * np.cos(la), r * np.cos(p) * np.sin(la), r * np.sin(p)]

    line = np.linalg.norm(xyz(lat1, lon1, z1) - xyz(lat2, lon2, z2), axis=1)
    np.testing.assert_allclose(hypocentral_distance(lat1, lon1, z1, lat2, lon2, z2), line,
                               rtol=1e-9)  # fmt: skip
    # the same epicentre: the depth difference; the same depth 0: the chord of the arc
    assert hypocentral_distance(46.0, 8.0, 5e3, 46.0, 8.0, 12e3) == pytest.approx(7e3, rel=1e-12)
    arc = epicentral_distance(46.0, 8.0, 47.0, 9.0)
    chord = 2.0 * EARTH_RADIUS * math.sin(arc / (2.0 * EARTH_RADIUS))
    assert hypocentral_distance(46.0, 8.0, 0.0, 47.0, 9.0, 0.0) == pytest.approx(chord, rel=1e-12)
    # close events: Pythagoras of the epicentral distance and the depth difference
    d = hypocentral_distance(46.0, 8.0, 10e3, 46.01, 8.0, 13e3)
    assert d == pytest.approx(math.hypot(0.01 * DEG, 3e3), rel=1e-3)


# --- the search ---------------------------------------------------------------------------


def awkward_catalogue(seed, n):
    """Random events with equal times, repeated positions and magnitudes, an antimeridian
    crossing and a polar cap."""
    rng = np.random.default_rng(seed)
    t = np.sort(rng.choice(np.linspace(0.0, 1e6, n // 2), n))
    lat = np.r_[rng.uniform(-20, 20, n // 2), rng.uniform(80, 90, n - n // 2)]
    lon = rng.uniform(170.0, 190.0, n)
    lon = np.where(lon > 180.0, lon - 360.0, lon)
    lon[: n // 3] += 360.0 * (lon[: n // 3] < 0)  # some in [0, 360)
    dup = rng.random(n) < 0.15
    src = rng.integers(0, n, n)
    lat[dup], lon[dup] = lat[src[dup]], lon[src[dup]]
    m = np.round(rng.uniform(2, 4, n), 1)
    z = np.round(rng.uniform(0, 30e3, n), -3)
    return t, lat, lon, z, m


@pytest.mark.parametrize("hypocentral", [False, True])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_tree_equals_brute_force_and_the_python_reference(seed, hypocentral):
    n = 180
    if seed == 2:
        t, lat, lon, z, m = awkward_catalogue(seed, n)
    else:
        ev = map_catalogue(seed, n)
        t, lat, lon, z, m = (ev[c].to_numpy() for c in ("t_hypo", "latitude", "longitude",
                                                       "depth", "magnitude"))  # fmt: skip
    depth = z if hypocentral else None
    df, b = (2.2 if hypocentral else 1.6), 1.0
    for r_min in (0.0, 500.0):
        ref_par, ref_le = mk.nearest_neighbour_map_reference(
            list(t), list(lat), list(lon), list(z), list(m), hypocentral, df, b, r_min
        )
        ref_par, ref_le = np.array(ref_par), np.array(ref_le)
        brute = nearest_neighbours_map(t, lat, lon, m, depth=depth, d_f=df, r_min=r_min,
                                       brute_force=True)  # fmt: skip
        np.testing.assert_array_equal(brute[0], ref_par)
        for leaf in (1, 4, 32):
            par, eta, T, R = nearest_neighbours_map(t, lat, lon, m, depth=depth, d_f=df,
                                                    r_min=r_min, leaf_size=leaf)  # fmt: skip
            np.testing.assert_array_equal(par, brute[0])  # bit for bit
            np.testing.assert_array_equal(eta, brute[1])
            np.testing.assert_array_equal(par, ref_par)  # parents exactly
            has = par >= 0
            with np.errstate(divide="ignore"):
                log_eta = np.log10(eta[has])
            fin = np.isfinite(ref_le[has])
            np.testing.assert_array_equal(np.isfinite(log_eta), fin)
            np.testing.assert_allclose(10.0 ** log_eta[fin], 10.0 ** ref_le[has][fin],
                                       rtol=1e-12)  # fmt: skip
            np.testing.assert_allclose((T * R)[has][fin], eta[has][fin], rtol=1e-12)
        if seed == 2 and r_min == 0.0 and not hypocentral:  # repeated epicentres: r = 0
            assert np.isneginf(ref_le).sum() > 5


def test_cluster_events_on_the_map_uses_the_map_search():
    ev = map_catalogue(3, 300)
    out = cluster_events(ev)
    par, eta, _, _ = nearest_neighbours_map(
        ev["t_hypo"], ev["latitude"], ev["longitude"], ev["magnitude"], d_f=1.6,
        r_min=out.attrs["clustering"]["r_min"],
    )  # fmt: skip
    np.testing.assert_array_equal(out["nearest_id"].to_numpy(), par)
    np.testing.assert_array_equal(out["eta"].to_numpy(), eta)
    # row order does not matter (parents named by event_id)
    ev["event_id"] = np.arange(len(ev))
    out = cluster_events(ev)
    shuffled = ev.sample(frac=1.0, random_state=1)
    again = cluster_events(shuffled)
    pd.testing.assert_series_equal(again["parent_id"].sort_index(), out["parent_id"])


def test_default_r_min_map_is_the_low_quantile_of_neighbour_distances():
    ev = map_catalogue(4, 150)
    lat, lon, z = (ev[c].to_numpy().copy() for c in ("latitude", "longitude", "depth"))
    lat[:10], lon[:10] = lat[10:20], lon[10:20]  # repeated positions do not count
    d = epicentral_distance(lat[:, None], lon[:, None], lat[None, :], lon[None, :])
    keep = np.unique(np.c_[lat, lon], axis=0, return_index=True)[1]
    d = d[np.ix_(keep, keep)]
    np.fill_diagonal(d, np.inf)
    assert default_r_min_map(lat, lon) == pytest.approx(np.quantile(d.min(axis=1), 0.1),
                                                        rel=1e-9)  # fmt: skip
    h = hypocentral_distance(lat[keep, None], lon[keep, None], z[keep, None],
                             lat[None, keep], lon[None, keep], z[None, keep])  # fmt: skip
    np.fill_diagonal(h, np.inf)
    assert default_r_min_map(lat[keep], lon[keep], z[keep]) == pytest.approx(
        np.quantile(h.min(axis=1), 0.1), rel=1e-9
    )
    # clustered coordinates on a 0.01 degree grid: about one grid step (0.75 km east,
    # 1.11 km north), where the continuous ones give less
    for seed in range(3):
        ev = etas_sequence_map(seed=seed)
        lat, lon = ev["latitude"].to_numpy(), ev["longitude"].to_numpy()
        assert default_r_min_map(lat, lon) < 700.0
        assert 740.0 < default_r_min_map(np.round(lat, 2), np.round(lon, 2)) < 1500.0


# --- the automatic choice and its record ---------------------------------------------------


def test_auto_picks_epicentral_on_the_map_and_records_it():
    ev = map_catalogue(5, 250)
    out = cluster_events(ev)
    assert out.attrs["cluster_distance"] == "epicentral"
    assert out.attrs["cluster_d_f"] == 1.6
    info = out.attrs["clustering"]
    assert info["distance"] == "epicentral" and info["distance_requested"] == "auto"
    assert info["d_f"] == 1.6 and info["earth_radius"] == 6371e3
    assert out.attrs["units"]["eta"] == "s m^1.6"
    explicit = cluster_events(ev, distance="epicentral", d_f=1.6)
    np.testing.assert_array_equal(explicit["parent_id"], out["parent_id"])
    # depth in the table does not change the automatic choice; hypocentral is asked for
    hyp = cluster_events(ev, distance="hypocentral")
    assert hyp.attrs["cluster_distance"] == "hypocentral" and hyp.attrs["cluster_d_f"] == 2.2
    assert not np.array_equal(hyp["eta"].to_numpy(), out["eta"].to_numpy())
    assert cluster_events(ev, d_f=1.2).attrs["cluster_d_f"] == 1.2
    # map columns win over x_hypo
    both = ev.assign(x_hypo=np.linspace(0.0, 1.0, len(ev)))
    assert cluster_events(both).attrs["cluster_distance"] == "epicentral"
    assert cluster_events(both, distance="hypocentre").attrs["cluster_distance"] == "hypocentre"


def test_auto_keeps_the_along_fault_distance_without_map_columns():
    ev = family_sequence(60, seed=2).drop(columns=["family_id", "role", "parent_id"])
    out = cluster_events(ev)
    assert out.attrs["cluster_distance"] == "hypocentre" and out.attrs["cluster_d_f"] == 1.0
    assert "distance_requested" in out.attrs["clustering"]
    old = cluster_events(ev, distance="hypocentre", d_f=1.0)
    for c in ("family_id", "role", "parent_id", "nearest_id", "eta", "T", "R"):
        np.testing.assert_array_equal(out[c].to_numpy(), old[c].to_numpy())
    assert out.attrs["clustering"]["eta0"] == old.attrs["clustering"]["eta0"]
    rup = cluster_events(ev, distance="rupture")
    assert rup.attrs["cluster_distance"] == "rupture" and rup.attrs["cluster_d_f"] == 1.0
    win = cluster_events(ev, method="window", window_time=2e-3, window_space=4e-3,
                         window_magnitude=-7.0)  # fmt: skip
    assert win.attrs["cluster_distance"] == "hypocentre" and win.attrs["cluster_d_f"] is None


def run_cli(argv):
    parser = argparse.ArgumentParser(prog="labquake")
    add_cluster_parser(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(argv)
    return args.func(args)


def test_cli_summary_names_the_distance(tmp_path, capsys):
    path = write_catalog(map_catalogue(6, 200), tmp_path / "map.csv")
    assert run_cli(["cluster", str(path), "-o", str(tmp_path / "f.csv")]) == 0
    line = capsys.readouterr().out.strip()
    assert len(line.splitlines()) == 1
    assert "distance epicentral (great-circle epicentral, chosen automatically), d_f = 1.6" in line
    argv = ["cluster", str(path), "-o", str(tmp_path / "g.csv"), "--distance", "hypocentral"]
    assert run_cli([*argv, "--d-f", "2.0"]) == 0
    assert "distance hypocentral (hypocentral), d_f = 2 ->" in capsys.readouterr().out
    lab = family_sequence(30, seed=1).drop(columns=["family_id", "role", "parent_id"])
    path = write_catalog(lab, tmp_path / "lab.csv")
    assert run_cli(["cluster", str(path), "-o", str(tmp_path / "h.csv")]) == 0
    out = capsys.readouterr().out
    assert "distance hypocentre (along-fault x_hypo, chosen automatically), d_f = 1" in out
    with pytest.raises(ValueError, match="needs a 'latitude' column"):
        run_cli(["cluster", str(path), "-o", str(tmp_path / "i.csv"), "--distance", "epicentral"])


# --- errors -------------------------------------------------------------------------------


def with_value(column, row, value):
    ev = map_catalogue(7, 40)
    ev.loc[row, column] = value
    return ev


@pytest.mark.parametrize(
    "events, options, message",
    [
        (with_value("latitude", 3, 91.5), {},
         r"^cluster_events: latitude = 91\.5 at row 3 \(distance='epicentral'\); expected a "
         r"finite latitude in \[-90, 90\] degrees$"),
        (with_value("latitude", 0, -90.01), {}, r"latitude = -90\.01 at row 0"),
        (with_value("longitude", 5, 361.0), {},
         r"longitude = 361\.0 at row 5 .*expected a finite longitude in \[-180, 360\] degrees"),
        (with_value("longitude", 2, -180.5), {}, r"longitude = -180\.5 at row 2"),
        (with_value("latitude", 7, np.nan), {}, r"latitude = nan at row 7 .*expected a finite"),
        (with_value("longitude", 1, np.inf), {}, r"longitude = inf at row 1"),
        (with_value("depth", 4, np.nan), {"distance": "hypocentral"},
         r"depth = nan at row 4 \(distance='hypocentral'\); expected a finite depth"),
        (with_value("depth", 9, np.nan), {}, None),  # epicentral: depth is not used
        (map_catalogue(7, 40, depth=False), {"distance": "hypocentral"},
         r"distance='hypocentral' needs a 'depth' column \[m below sea level\]"),
        (family_sequence(20, seed=0), {"distance": "epicentral"},
         r"distance='epicentral' needs a 'latitude' column \[degrees\]; the catalogue has none"),
        (map_catalogue(7, 40).drop(columns="longitude"), {},
         r"has a 'latitude' column but no 'longitude'; expected both"),
        (map_catalogue(7, 40), {"distance": "great-circle"}, r"distance='great-circle'; expected"),
        (map_catalogue(7, 40), {"d_f": 0.0}, r"d_f=0\.0; expected a finite value > 0"),
    ],
)  # fmt: skip
def test_bad_map_input_is_one_line_naming_the_field(events, options, message):
    if message is None:
        cluster_events(events, **options)
        return
    with pytest.raises(ValueError, match=message) as err:
        cluster_events(events, **options)
    assert "\n" not in str(err.value)


def test_window_method_on_the_map():
    # three events near the antimeridian: 1 km apart across it, and one 50 km away
    lat = np.array([0.0, 0.0, 0.45])
    lon = np.array([179.9955, -179.9955, 179.9955])
    head = window_clusters(
        [0.0, 10.0, 20.0], None, [4.0, 2.0, 2.0], latitude=lat, longitude=lon,
        window_time=100.0, window_space=5e3, window_magnitude=4.0,
    )  # fmt: skip
    np.testing.assert_array_equal(head, [0, 0, 2])
    ev = pd.DataFrame({"t_hypo": [0.0, 10.0, 20.0], "latitude": lat, "longitude": lon,
                       "magnitude": [4.0, 2.0, 2.0]})  # fmt: skip
    out = cluster_events(ev, method="window", window_time=100.0, window_space=5e3,
                         window_magnitude=4.0)  # fmt: skip
    assert out["role"].tolist() == ["mainshock", "aftershock", "isolated"]
    assert out.attrs["cluster_distance"] == "epicentral"


# --- ETAS on the map ---------------------------------------------------------------------


def test_etas_map_truth_is_consistent_and_seeded():
    ev = etas_sequence_map(seed=3)
    pd.testing.assert_frame_equal(ev, etas_sequence_map(seed=3))
    assert not ev.equals(etas_sequence_map(seed=4))
    lat_min, lat_max, lon_min, lon_max = SWISS_RECTANGLE
    assert ev["latitude"].between(lat_min, lat_max).all()
    assert ev["longitude"].between(lon_min, lon_max).all()
    assert ev["depth"].between(0.0, 25e3).all()
    t = ev["t_hypo"].to_numpy()
    assert np.all(np.diff(t) >= 0) and t.min() >= 0 and t.max() <= 10 * YEAR
    par, gen = ev["parent_id"].to_numpy(), ev["generation"].to_numpy()
    child = par >= 0
    assert 0.2 * len(ev) < child.sum() < 0.8 * len(ev)
    assert np.all(t[par[child]] <= t[child])
    np.testing.assert_array_equal(gen[child], gen[par[child]] + 1)
    fam = ev["family_id"].to_numpy()
    np.testing.assert_array_equal(fam[child], fam[par[child]])
    assert ev.attrs["units"]["latitude"] == "degrees_north" and ev.attrs["units"]["depth"] == "m"


def test_etas_map_distance_law():
    """Offspring distances follow P(> r) = (1 + r²/d²)^(1 - q) (a region large enough that
    almost none leave it)."""
    q, spread = 1.5, 300.0
    ev = etas_sequence_map(200.0 / YEAR, duration=5 * YEAR, region=(-60.0, 60.0, -180.0, 180.0),
                           spread=spread, spatial_q=q, seed=2)  # fmt: skip
    par = ev["parent_id"].to_numpy()
    child = np.flatnonzero(par >= 0)
    lat, lon, m = (ev[c].to_numpy() for c in ("latitude", "longitude", "magnitude"))
    r = epicentral_distance(lat[par[child]], lon[par[child]], lat[child], lon[child])
    s = r / (spread * 10.0 ** (0.5 * (m[par[child]] - 2.0)))
    assert child.size > 300
    assert stats.kstest(s, lambda v: 1.0 - (1.0 + v * v) ** (1.0 - q)).pvalue > 1e-3
    # and not the 1-D law of etas_sequence
    nu = 2 * q - 1
    assert stats.kstest(s * np.sqrt(nu), lambda v: 2 * stats.t.cdf(v, nu) - 1).pvalue < 1e-3


def test_etas_map_refuses_bad_parameters():
    with pytest.raises(ValueError, match="supercritical"):
        etas_sequence_map(branching_ratio=1.0)
    with pytest.raises(ValueError, match="spatial_q"):
        etas_sequence_map(spatial_q=1.0)
    with pytest.raises(ValueError, match="region"):
        etas_sequence_map(region=(47.8, 45.8, 5.9, 10.5))
    with pytest.raises(ValueError, match="max_events"):
        etas_sequence_map(branching_ratio=0.9, max_events=100)


def test_expected_f1_threshold():
    y = np.array([1.0, 2.0, 3.0, 4.0])
    assert th.expected_f1_threshold(y, [1.0, 1.0, 0.0, 0.0])[:2] == (2.5, 1.0)
    assert th.expected_f1_threshold(y[::-1], [0.0, 0.0, 1.0, 1.0])[0] == 2.5
    assert th.expected_f1_threshold(y, [0.9, 0.8, 0.6, 0.1])[2] == 3
    # equal values are not split
    assert th.expected_f1_threshold([1.0, 1.0, 2.0], [1.0, 0.0, 0.0])[2] in (0, 2)


SEEDS = range(5)


def map_rows():
    rows = []
    for name in sorted(ETAS_MAP_SETS):
        for seed in SEEDS:
            truth = etas_sequence_map(seed=seed, **ETAS_MAP_SETS[name])
            out = cluster_events(truth.drop(columns=TRUTH))
            rows.append((name, seed, truth, out))
    return rows


@pytest.fixture(scope="module")
def clustered():
    return map_rows()


def test_map_default_f1_within_10_percent_of_hindsight(clustered):
    for name, seed, truth, out in clustered:
        assert out.attrs["cluster_distance"] == "epicentral"
        f1 = triggered_f1(out, truth)["f1"]
        best = best_triggered_f1(out, truth)["f1"]
        assert f1 >= 0.9 * best, (name, seed, f1, best, out.attrs["clustering"]["threshold"])
        assert "expected-F1" in out.attrs["clustering"]["threshold"]["choice"]


def test_map_default_f1_on_hypocentres():
    for seed in SEEDS:
        truth = etas_sequence_map(seed=seed)
        out = cluster_events(truth.drop(columns=TRUTH), distance="hypocentral")
        best = best_triggered_f1(out, truth)["f1"]
        assert triggered_f1(out, truth)["f1"] >= 0.9 * best, seed


def bruces_f1(truth):
    """F1 of "triggered" of bruces' cutoff threshold on its own η (UTM, km, years)."""
    import logging
    import warnings

    import bruces

    origin = pd.Timestamp("2000-01-01") + pd.to_timedelta(truth["t_hypo"].to_numpy(), unit="s")
    cat = bruces.Catalog(
        origin_times=origin.to_numpy(),
        latitudes=truth["latitude"].to_numpy(),
        longitudes=truth["longitude"].to_numpy(),
        magnitudes=truth["magnitude"].to_numpy(),
    )
    level = logging.root.manager.disable
    logging.disable(logging.WARNING)  # "does not appear to be bimodal"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            e0 = cat.fit_cutoff_threshold(d=1.6, w=1.0)
    finally:
        logging.disable(level)
    if e0 is None:
        return None
    T, R = cat.time_space_distances(1.6, 1.0, False, return_logs=True, prune_nans=False)
    linked = np.isfinite(T + R) & (T + R < e0)  # bruces' rows are in time order, as ours
    true = truth["parent_id"].to_numpy() >= 0
    return 2.0 * np.sum(linked & true) / (linked.sum() + true.sum())


def test_map_default_f1_at_least_bruces(clustered):
    pytest.importorskip("bruces")
    ours, theirs = [], []
    for name, seed, truth, out in clustered:
        f1 = triggered_f1(out, truth)["f1"]
        b = bruces_f1(truth)
        if b is None:  # bruces finds no threshold: it links nothing
            continue
        assert f1 >= b - 0.01, (name, seed, f1, b)
        ours.append(f1)
        theirs.append(b)
    assert len(ours) >= 8
    assert np.mean(ours) >= np.mean(theirs) + 0.02, (np.mean(ours), np.mean(theirs))


def test_map_poisson_catalogues_stay_isolated():
    for seed in range(4):
        ev = etas_sequence_map(40.0 / YEAR, branching_ratio=0.0, seed=seed).drop(columns=TRUTH)
        out = cluster_events(ev)
        assert (out["role"] == "isolated").mean() > 0.9, seed
