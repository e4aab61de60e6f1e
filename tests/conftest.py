"""Shared fixtures: small synthetic runs (seeded) and helpers."""

import os

import numpy as np
import pytest
import xarray as xr
from hypothesis import settings

# CI runs the same examples every time (derandomized); LABQUAKE_HYPOTHESIS=explore searches anew.
settings.register_profile("ci", derandomize=True, print_blob=True)
settings.register_profile("explore", derandomize=False, print_blob=True)
settings.load_profile(os.environ.get("LABQUAKE_HYPOTHESIS", "ci"))


def pytest_configure(config):
    # ObsPy's deprecation warning when UTCDateTime objects of different precision are
    # compared (truth-testing an Origin, `event.preferred_origin() or ...`) will become an
    # exception in a later ObsPy: an error in every test, not only the QuakeML ones
    config.addinivalue_line(
        "filterwarnings", "error:Comparing UTCDateTime objects of different precision"
    )


# the files of the longest tests, run first by the workers of pytest-xdist (the README's
# ``-n 2 --dist loadfile --no-loadscope-reorder``; the order otherwise kept): the worker that
# took a file of minutes near the end would finish alone, the other idle.  (One process
# keeps the files' order: the compile check started below then runs beside them all.)
SLOW_FIRST = ("test_solver_cuda.py", "test_solver_compile.py", "test_docs_build.py",
              "test_cli.py", "test_solver_faithful.py", "test_cli_newuser.py",
              "test_pipeline_demo.py", "test_sweep.py")  # fmt: skip


@pytest.hookimpl(trylast=True)  # after -k and -m have deselected: only if it will run
def pytest_collection_modifyitems(session, config, items):
    if os.environ.get("PYTEST_XDIST_WORKER"):
        rank = {name: k for k, name in enumerate(SLOW_FIRST)}
        items.sort(key=lambda item: rank.get(item.path.name, len(rank)))  # (a stable sort)
    # the compile check (tests/test_solver_compile.py) compiles the step kernels on an
    # empty numba cache in an interpreter of its own, about two minutes of one core: started
    # here, once the suite is known to hold it, it runs beside the other tests; a worker of
    # pytest-xdist collects every file but runs only some, so there the test starts it
    if os.environ.get("PYTEST_XDIST_WORKER"):
        return
    for item in items:
        if item.path.name == "test_solver_compile.py":
            started = item.module.start_check()
            config.stash[item.module.COMPILE_CHECK] = started
            _STARTED.append(started)
            return


_STARTED = []  # (process, cache folder) of the compile check


def pytest_sessionfinish(session, exitstatus):
    # a session stopped before the compile check collected it: stop it, remove its cache
    import shutil

    for proc, cache in _STARTED:
        proc.kill()
        proc.wait()
        shutil.rmtree(cache, ignore_errors=True)


def fault_dataset(v, t=None, x=None, tau=None, **attrs):
    """A minimal valid root-group Dataset around a slip-rate array (nt, nx)."""
    v = np.asarray(v)
    nt, nx = v.shape
    t = np.arange(nt) * 1e-7 if t is None else np.asarray(t, float)
    x = np.arange(nx) * 1e-5 if x is None else np.asarray(x, float)
    data = {"slip_rate": (("time", "x"), v, {"units": "m/s", "long_name": "slip rate"})}
    if tau is not None:
        data["shear_stress"] = (("time", "x"), tau, {"units": "Pa", "long_name": "shear stress"})
    base = {
        "schema_version": "1",
        "source": "tests",
        "shear_modulus": 30e9,
        "out_of_plane_width": 1e-2,
    }
    base.update(attrs)
    return xr.Dataset(
        data,
        coords={
            "time": ("time", t, {"units": "s", "long_name": "time"}),
            "x": ("x", x, {"units": "m", "long_name": "along-fault position"}),
        },
        attrs=base,
    )


def write_catalog_unchecked(events, path):
    """A CSV catalogue written as ``write_catalog`` writes one but without its row checks:
    a file another tool (or an older labquake) could have left, for the readers' tests."""
    from unittest import mock

    from labquake.data_schema import write_catalog

    with mock.patch("labquake.data_schema.catalog_io.check_rows"):
        return write_catalog(events, path)


@pytest.fixture
def make_fault():
    return fault_dataset


def _same_run_files(a, b, groups=(None, "history", "grains")):
    """Two run files hold the same bits: every variable of each group, and its sizes."""
    for group in groups:
        with (xr.open_dataset(a, engine="h5netcdf", group=group) as da,
              xr.open_dataset(b, engine="h5netcdf", group=group) as db):  # fmt: skip
            assert da.sizes == db.sizes, group
            for name in da.variables:
                np.testing.assert_array_equal(da[name].values, db[name].values,
                                              err_msg=f"{group}/{name}")  # fmt: skip


@pytest.fixture
def same_run_files():
    """:func:`_same_run_files`: a run file against another, bit for bit."""
    return _same_run_files
