"""Detection kernels against the slow reference in _reference_detect.py."""

import numpy as np
import pandas as pd
import pytest
from scipy import ndimage

from labquake.catalog import _detect_kernels as K
from labquake.catalog import detect_events
from labquake.catalog.detect import _forward_origin

from . import _reference_detect as ref
from .conftest import fault_dataset


def _blobby_field(seed, nt=60, nx=25, nan_fraction=0.0):
    """Smoothed random field: blobs of slip of many shapes, plus a stress field."""
    rng = np.random.default_rng(seed)
    v = ndimage.gaussian_filter(rng.normal(size=(nt, nx)), (2.0, 1.5))
    v = np.clip(v / v.std(), 0, None)
    tau = 1e7 + 1e6 * ndimage.gaussian_filter(rng.normal(size=(nt, nx)), 2.0)
    t = np.cumsum(rng.uniform(0.5, 1.5, nt)) * 1e-7
    x = np.cumsum(rng.uniform(0.5, 1.5, nx)) * 1e-5
    if nan_fraction:
        v[rng.random(v.shape) < nan_fraction] = np.nan
        v[rng.integers(0, nt - 4), rng.integers(0, nx)] = np.nan  # also a 3-sample run
    return v, tau, t, x


def test_fill_short_gaps_matches_reference():
    rng = np.random.default_rng(3)
    v = rng.random((40, 7))
    mask = rng.random(v.shape) < 0.25
    v[mask] = np.nan
    for max_gap in (0, 1, 2, 5):
        a = v.copy()
        n = K.fill_short_gaps(a, max_gap)
        b = ref.fill_gaps(v, max_gap)
        np.testing.assert_array_equal(np.isnan(a), np.isnan(b))
        np.testing.assert_allclose(a[~np.isnan(a)], b[~np.isnan(b)], rtol=0, atol=1e-15)
        assert n == np.count_nonzero(np.isnan(v) & ~np.isnan(a))


@pytest.mark.parametrize("m", [1, 2, 3, 4, 7])
def test_forward_origin_spreads_forward(m):
    a = np.zeros(20, np.uint8)
    a[5] = 1
    out = ndimage.maximum_filter1d(a, size=m + 1, origin=_forward_origin(m), mode="constant")
    assert np.flatnonzero(out).tolist() == list(range(5, 6 + m))


COLUMNS = [
    "t_start", "t_end", "t_hypo", "x_hypo", "x_min", "x_max", "slip_mean", "slip_max",
    "peak_slip_rate", "moment", "stress_drop", "stress_drop_energy", "energy_dissipated",
    "energy_radiated", "energy_fracture", "energy_heat", "rupture_velocity",
    "rupture_velocity_min", "rupture_velocity_max", "rupture_velocity_unresolved", "n_stations",
    "n_samples", "gap", "truncated", "truncated_by",
]  # fmt: skip


@pytest.mark.parametrize(
    ("seed", "merge", "nan_fraction"),
    [
        (0, {}, 0.0),
        (1, {}, 0.0),
        (2, {"merge_samples": 2}, 0.0),
        (3, {"merge_stations": 1}, 0.0),
        (4, {"merge_samples": 1, "merge_stations": 2}, 0.0),
        (5, {"connectivity": 1}, 0.0),
        (6, {"connectivity": 1, "merge_samples": 1}, 0.0),
        (7, {}, 0.03),
        (9, {"max_gap": 0}, 0.03),  # every NaN is missing data, also inside event spans
        (10, {"max_gap": 2, "merge_stations": 1}, 0.05),
    ],
)
def test_detect_events_matches_reference(seed, merge, nan_fraction):
    v, tau, t, x = _blobby_field(seed, nan_fraction=nan_fraction)
    thr, thr_off = 1.2, 0.6
    ds = fault_dataset(v, t=t, x=x, tau=tau)
    got = detect_events(ds, thr, thr_off, **merge)
    want = ref.reference_catalogue(
        v, tau, t, x, thr, thr_off, ds.attrs["shear_modulus"], ds.attrs["out_of_plane_width"],
        **merge,
    )  # fmt: skip
    assert len(got) == len(want) > 3
    for k, w in enumerate(want):
        row = got.iloc[k]
        for c in COLUMNS:
            if isinstance(w[c], bool | np.bool_ | str):
                assert row[c] == w[c], (k, c)
            elif np.isnan(w[c]):
                assert np.isnan(row[c]), (k, c)
            else:
                assert row[c] == pytest.approx(w[c], rel=1e-12, abs=1e-300), (k, c)


def test_chunked_equals_in_memory_on_reference_fields(tmp_path):
    from labquake.data_schema import write_run

    v, tau, t, x = _blobby_field(11, nt=300, nx=20, nan_fraction=0.01)
    path = tmp_path / "run.nc"
    write_run(fault_dataset(v, t=t, x=x, tau=tau), path, chunk_bytes=4096)
    a = detect_events(path, 1.2, 0.6, merge_samples=2)
    for block in (1, 7, 50, 299):
        b = detect_events(path, 1.2, 0.6, merge_samples=2, block_rows=block)
        assert len(b) == len(a) > 10
        pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_first_seed_pixels_matches_raster_scan():
    rng = np.random.default_rng(8)
    v = rng.random((30, 12))
    lab, n = ndimage.label(v > 0.4, structure=np.ones((3, 3)))
    rows, cols = K.first_seed_pixels(lab, v, 0.8, n)
    for lbl in range(1, n + 1):
        seeds = np.argwhere((lab == lbl) & (v > 0.8))  # row-major order
        if len(seeds):
            assert (rows[lbl], cols[lbl]) == tuple(seeds[0])
        else:
            assert rows[lbl] == cols[lbl] == -1
    assert rows[0] == -1
