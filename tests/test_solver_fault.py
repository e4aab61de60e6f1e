"""Fault runs: stations, the streaming writer (killed mid-run), a short sawcut run file."""

import itertools
import os
import signal
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
import xarray as xr

from labquake.data_schema import open_run
from labquake.solver import load_scene, simulate
from labquake.solver.continuum.fem import element_stress
from labquake.solver.experiments.sawcut import SawcutRun, SawcutSpec
from labquake.solver.output.stations import build_stations, sample_stations


def _sample(model, st):
    out = [np.zeros(st.n) for _ in range(4)]
    theta, mu = sample_stations(
        model.point_q, model.point_v, st.ref_q, st.origin, st.lower_a, st.lower_b,
        st.lower_xi, st.lower_chain, st.upper_chain, st.upper_j, st.adj_ptr, st.adj_tri,
        st.adj_w, st.weights, model.tri, model.tri_dndx, model.tri_lam, model.tri_mu,
        model.corotational, *out, 0.0,  # (the period passed as the solver's calls pass it)
    )  # fmt: skip
    return np.degrees(theta), mu, out



def test_a_station_facing_a_segment_shrunk_to_a_point_is_a_nan_sample():
    """The upper chain's points pulled onto one point: every segment has zero length along
    the fault, so no station can interpolate; each sample is NaN (numpy's error model, as
    on the CUDA target) instead of a ZeroDivisionError out of the time loop."""
    run = SawcutRun(SawcutSpec())
    m, g = run.model, run.geometry
    st = build_stations(m, run.lower, run.upper, g["origin"], 60.0, run.spec.grain_size)
    m.point_q[st.upper_chain] = m.point_q[st.upper_chain[0]]
    _, _, (rate, slip, normal, _) = _sample(m, st)
    assert np.isnan(rate).all() and np.isnan(slip).all()
    assert np.isfinite(normal).all()  # (the lower side's stress is still there)


def test_stations_measure_slip_rate_slip_and_the_stresses_of_eqs_4_5():
    run = SawcutRun(SawcutSpec())
    m, g = run.model, run.geometry
    st = build_stations(m, run.lower, run.upper, g["origin"], 60.0, run.spec.grain_size)
    assert st.n > 50 and np.all(np.diff(st.x) > 0)
    assert st.x[0] > 0 and st.x[-1] < g["fault_length"]
    theta, _, (rate, slip, _, _) = _sample(m, st)
    assert theta == pytest.approx(60.0, abs=1e-9)
    assert np.abs(rate).max() == 0 and np.abs(slip).max() < 1e-15
    # the upper half slides down the fault by 3 um at 0.5 m/s: slip and rate, sense of loading
    t = g["tangent"]
    m.point_q[run.upper.points] -= 3e-6 * t
    m.point_v[run.upper.points] = -0.5 * t
    _, _, (rate, slip, _, _) = _sample(m, st)
    np.testing.assert_allclose(rate, 0.5, rtol=1e-12)
    np.testing.assert_allclose(slip, 3e-6, rtol=1e-9)
    # far more slip than the station spacing: each station finds the point now facing it
    m.point_q[run.upper.points] -= 300e-6 * t
    _, _, (_, slip, _, _) = _sample(m, st)
    np.testing.assert_allclose(slip, 303e-6, rtol=1e-9)
    # a uniform strain of the lower continuum: its stress projected with Eqs. 4-5
    lo = run.lower.points
    x0 = st.ref_q[lo]
    grad = np.array([[-1e-3, 2e-4], [2e-4, -2e-3]])
    m.point_q[lo] = x0 + (x0 - x0.mean(0)) @ grad.T
    sxx, syy, sxy = element_stress(m)[run.lower.triangles][0]
    theta, mu, (_, _, normal, shear) = _sample(m, st)
    c, s = np.cos(np.radians(theta)), np.sin(np.radians(theta))
    # Eqs. 4-5 are written for compression-positive stresses s' = -s; the shear is signed
    # positive in the sense of loading (the paper's Eq. 5 with the opposite sign)
    eq4 = -(sxx * s**2 + syy * c**2 - 2 * sxy * s * c)
    eq5 = -((sxx - syy) * c * s + sxy * (s**2 - c**2))
    np.testing.assert_allclose(normal, eq4, rtol=1e-9)
    np.testing.assert_allclose(shear, -eq5, rtol=1e-9)
    assert mu == pytest.approx(shear[0] / normal[0], rel=1e-9)


WRITER_SCRIPT = textwrap.dedent(
    """
    import sys, numpy as np
    from labquake.solver.output.writer import RunWriter
    from labquake.solver.drivers.fault import FAULT_HISTORY
    w = RunWriter(sys.argv[1], np.linspace(0, 1e-3, 8), {"schema_version": "1",
                  "source": "test", "shear_modulus": 2.7e10, "out_of_plane_width": 1.0},
                  FAULT_HISTORY, n_grains=3, compression="gzip")
    t = 0.0
    for k in range(100000):
        times = t + 1e-7 * np.arange(1, 33)
        t = times[-1]
        w.append_fault(times, {v: np.full((32, 8), float(k)) for v in
                               ("slip_rate", "slip", "shear_stress", "normal_stress")})
        w.append_history(times[:1], {h: [float(k)] for h in FAULT_HISTORY})
        w.flush("running")
        print(k, flush=True)
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("kill_after", [20, 33, 47])
def test_a_killed_writer_leaves_a_file_readable_up_to_its_last_flush(tmp_path, kill_after):
    """SIGKILL while the writer appends: every row flushed before is read back, even with
    ``compression="gzip"`` asked (only the grain snapshots take it; compressed row chunks,
    rewritten by each append, were left unreadable by a kill, flushed rows included)."""
    path = tmp_path / "killed.nc"
    proc = subprocess.Popen([sys.executable, "-c", WRITER_SCRIPT, str(path)],
                            stdout=subprocess.PIPE, text=True)  # fmt: skip
    flushed = -1
    for line in proc.stdout:
        flushed = int(line)
        if flushed >= kill_after:
            os.kill(proc.pid, signal.SIGKILL)
            break
    proc.wait()
    assert proc.returncode == -signal.SIGKILL
    ds = xr.open_dataset(path, engine="h5netcdf")
    rows = ds.sizes["time"]
    assert rows >= 32 * (flushed + 1)  # every flushed block is there
    assert ds.attrs["status"] == "running"
    for name in ("slip_rate", "slip", "shear_stress", "normal_stress"):
        np.testing.assert_array_equal(ds[name].values[: 32 * (flushed + 1), 0],
                                      np.repeat(np.arange(flushed + 1.0), 32))  # fmt: skip
    h = xr.open_dataset(path, group="history", engine="h5netcdf")
    assert h.sizes["time"] >= flushed + 1
    np.testing.assert_array_equal(h["time"].values[: flushed + 1] > 0, True)


def test_only_the_grain_snapshots_take_the_compression(tmp_path):
    """The row-appended variables carry no filter whatever ``compression`` says, unless
    ``compress_rows``; the grain snapshots carry the one asked."""
    import h5py

    from labquake.solver.drivers.fault import FAULT_HISTORY
    from labquake.solver.output.writer import RunWriter

    w = RunWriter(tmp_path / "r.nc", np.linspace(0, 1e-3, 8), {"schema_version": "1"},
                  FAULT_HISTORY, n_grains=3, compression="gzip",
                  z=np.linspace(-1, 1, 5))  # fmt: skip
    w.close("complete")
    with h5py.File(tmp_path / "r.nc", "r") as f:
        rows = [f[n] for n in ("slip_rate", "slip", "shear_stress", "normal_stress")]
        rows += [f["history"][n] for n in FAULT_HISTORY]
        rows += [f["interface"][n] for n in ("damage_profile", "shear_rate_profile",
                                             "axial_strain", "mean_slip")]  # fmt: skip
        assert [d.name for d in rows if d.compression is not None] == []
        assert {f["grains"][n].compression for n in ("x", "y", "damage")} == {"gzip"}
    # asked for (not kill-safe): the rows are compressed too
    w = RunWriter(tmp_path / "c.nc", np.linspace(0, 1e-3, 8), {"schema_version": "1"},
                  FAULT_HISTORY, compression="lzf", compress_rows=True)  # fmt: skip
    w.close("complete")
    with h5py.File(tmp_path / "c.nc", "r") as f:
        assert {f[n].compression for n in ("slip_rate", "slip")} == {"lzf"}

def _written(path, blocks, grains=True):
    """A run file of ``blocks`` blocks of 32 fault rows (block k holds k), one history row
    and one grain snapshot per block; the writer left open."""
    from labquake.solver.drivers.fault import FAULT_HISTORY
    from labquake.solver.output.writer import RunWriter

    w = RunWriter(path, np.linspace(0, 1e-3, 8), {"schema_version": "1", "source": "test",
                  "shear_modulus": 2.7e10, "out_of_plane_width": 1.0}, FAULT_HISTORY,
                  n_grains=3 if grains else 0, compression=None)  # fmt: skip
    for k in blocks:
        _append_block(w, k)
    return w


def _append_block(w, k):
    from labquake.solver.drivers.fault import FAULT_HISTORY

    times = 1e-7 * np.arange(32 * k, 32 * (k + 1))
    w.append_fault(times, {v: np.full((32, 8), float(k)) for v in
                           ("slip_rate", "slip", "shear_stress", "normal_stress")})  # fmt: skip
    w.append_history(times[:1], {h: [float(k)] for h in FAULT_HISTORY})
    if w.n_grains:
        w.append_grains(times[0], np.full(3, k), np.full(3, k), np.full(3, k))


@pytest.mark.parametrize("detached", ["slip", None])
def test_a_reopened_file_grows_every_variable_even_one_its_dimension_lost(
    tmp_path, detached, same_run_files
):
    """A kill in the middle of a write can leave the ``time`` dimension's list of its
    variables without one of them (HDF5 is not journalled): resizing the dimension then
    left that variable behind, and the next append failed ("Can't broadcast (20, 31) ->
    (0, 31)").  Reopening cuts back and grows each variable itself, re-attached."""
    import h5py

    from labquake.solver.drivers.fault import FAULT_HISTORY
    from labquake.solver.output.writer import RunWriter

    whole = _written(tmp_path / "whole.nc", range(5))
    whole.close("complete")
    w = _written(tmp_path / "killed.nc", range(3))  # rows past the checkpoint (2 blocks)
    checkpoint = dict(w.rows)
    _append_block(w, 2)
    w.close("running")
    if detached:
        with h5py.File(tmp_path / "killed.nc", "a") as f:
            f[detached].dims[0].detach_scale(f["time"])
            assert len(f["time"].attrs["REFERENCE_LIST"]) == 3  # the state a kill left
    checkpoint["fault"] -= 32  # the checkpoint was written after block 1
    checkpoint["history"] -= 1
    checkpoint["grains"] -= 1
    w = RunWriter.reopen(tmp_path / "killed.nc", FAULT_HISTORY, checkpoint)
    for k in (2, 3, 4):
        _append_block(w, k)
    w.close("complete")
    with h5py.File(tmp_path / "killed.nc", "r") as f:
        assert len(f["time"].attrs["REFERENCE_LIST"]) == 4  # the four fault variables
    same_run_files(tmp_path / "whole.nc", tmp_path / "killed.nc")


def test_a_file_shorter_than_its_checkpoint_is_refused_and_left_as_it_was(tmp_path):
    import hashlib

    import h5py

    from labquake.solver.drivers.fault import FAULT_HISTORY
    from labquake.solver.output.writer import RunWriter

    path = tmp_path / "killed.nc"
    w = _written(path, range(3))
    rows = dict(w.rows)
    w.close("running")
    with h5py.File(path, "a") as f:
        f["shear_stress"].resize(50, axis=0)  # rows lost before the checkpoint's 96
    before = hashlib.sha256(path.read_bytes()).hexdigest()
    with pytest.raises(ValueError, match=r"'shear_stress' holds 50 rows, its checkpoint 96"):
        RunWriter.reopen(path, FAULT_HISTORY, rows)
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before
    with pytest.raises(ValueError, match=r"'history/time' holds 3 rows, its checkpoint 4"):
        RunWriter.reopen(path, FAULT_HISTORY, {**rows, "fault": 50, "history": 4})
    assert hashlib.sha256(path.read_bytes()).hexdigest() == before


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    """A reduced demo (d = 100 um, 142 grains) through stage 1 and 4 us of loading, the
    stations sampled every 20 steps.  Straight-cut layers: two grains per layer would make
    the rough surfaces' settling (half a grain, 50 um) longer than the whole run."""
    scene = load_scene("demo", grain_size=100e-6, t_end=10e-6, isotropic_duration=6e-6,
                       output_interval=20e-9, fault_surface="flat")  # fmt: skip
    path = simulate(scene, tmp_path_factory.mktemp("fault") / "run.nc", progress=False)
    return scene, path


@pytest.mark.slow
def test_fault_run_file_follows_the_contract(short_run):
    scene, path = short_run
    ds = open_run(path)  # validates the schema
    assert ds.attrs["status"] == "complete" and ds.attrs["scene"] == "demo"
    for key in ("loading_velocity", "fault_length", "fault_angle_deg", "sigma3", "config",
                "seed"):  # fmt: skip
        assert key in ds.attrs
    assert ds.attrs["loading_velocity"] == scene.plate_velocity
    # every contact followed: no walk cut short, no live contact left out by a rebuild
    assert ds.attrs["stuck_walks"] == 0 and ds.attrs["dropped_live"] == 0
    for name in ("slip_rate", "slip", "shear_stress", "normal_stress"):
        assert ds[name].dims == ("time", "x") and np.isfinite(ds[name].values).all()
    h = open_run(path, group="history")
    for name in ("sigma1", "sigma3", "axial_strain", "friction_apparent", "friction_fault",
                 "kinetic_energy", "strain_energy", "damping_work", "damage_work",
                 "external_work", "radiated_work", "energy_residual"):  # fmt: skip
        assert "units" in h[name].attrs and "long_name" in h[name].attrs
    # stage 1 ends isotropic: fault normal stress ~ sigma3, no shear
    iso = ds.sel(time=h.time[h.stage == 0][-1].item(), method="nearest")
    assert float(iso.normal_stress.mean()) == pytest.approx(scene.sigma3, rel=0.05)
    assert abs(float(iso.shear_stress.mean())) < 0.05 * scene.sigma3
    # loading: axial stress and shear stress rise
    assert h.sigma1.values[-1] > 1.2 * scene.sigma3
    assert float(ds.shear_stress.isel(time=-1).mean()) > 0.1 * scene.sigma3
    e = h.energy_residual.values
    scale = h.external_work.values[-1]
    assert np.abs(e).max() < 1e-2 * scale


@pytest.mark.slow
def test_slip_is_the_time_integral_of_the_slip_rate(short_run):
    _, path = short_run
    ds = open_run(path)
    t = ds.time.values
    rate = ds.slip_rate.values
    slip = ds.slip.values
    integral = np.concatenate([np.zeros((1, rate.shape[1])),
                               np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t)[:, None],
                                         axis=0)])  # fmt: skip
    # slip is a displacement jump, measured independently of the rate: they agree to the
    # trapezoid error of the output interval (measured: 290, 18, 3.3 nm of 1.8-2.8 um for
    # intervals of 158, 32, 8 ns: the rate rings with the grain layer's vibrations),
    # down to the facing point's elastic strain (0.1 %)
    err = np.abs((slip - slip[0]) - integral).max()
    assert err < 0.02 * np.abs(slip - slip[0]).max() + 1e-9


@pytest.mark.slow
def test_a_complete_run_file_is_not_overwritten(short_run):
    scene, path = short_run
    with pytest.raises(FileExistsError, match="complete run"):
        simulate(scene, path, progress=False)


RESTART_SCENE = dict(grain_size=100e-6, t_end=10e-6, isotropic_duration=6e-6,
                     snapshot_interval=1e-6, fault_surface="flat")  # fmt: skip


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    scene = load_scene("demo", **RESTART_SCENE)
    return simulate(scene, tmp_path_factory.mktemp("restart") / "whole.nc", progress=False)


@pytest.mark.slow
def test_stopped_and_resumed_run_is_bitwise_the_uninterrupted_one(
    uninterrupted, tmp_path, same_run_files
):
    from labquake.solver import resume

    scene = load_scene("demo", **RESTART_SCENE)
    path = simulate(scene, tmp_path / "stopped.nc", progress=False, stop_at=7.3e-6)
    assert xr.open_dataset(path, engine="h5netcdf").attrs["status"] == "stopped"
    resume(path, progress=False)
    assert xr.open_dataset(path, engine="h5netcdf").attrs["status"] == "complete"
    same_run_files(uninterrupted, path)


@pytest.mark.slow
def test_rows_written_in_small_blocks_are_the_same_file(uninterrupted, tmp_path, monkeypatch,
                                                        same_run_files):  # fmt: skip
    """The history rows waited in Python lists for the next snapshot (memory growing with
    the snapshot interval); they are now written a block at a time, as the fault rows.
    Blocks of 3 rows instead of 256 give the same file."""
    from labquake.solver.drivers.fault import FaultRunner

    monkeypatch.setattr(FaultRunner, "HISTORY_BLOCK", 3)
    rows = []
    append = FaultRunner._record

    def record(self, *args, **kwargs):
        append(self, *args, **kwargs)
        rows.append(len(self.hist_rows["time"]))

    monkeypatch.setattr(FaultRunner, "_record", record)
    path = simulate(load_scene("demo", **RESTART_SCENE), tmp_path / "blocks.nc", progress=False)
    assert len(rows) >= 10 and max(rows) < 3
    same_run_files(uninterrupted, path)


KILL_SCRIPT = textwrap.dedent(
    """
    import sys
    from labquake.solver import load_scene, simulate
    scene = load_scene("demo", **eval(sys.argv[2]))
    simulate(scene, sys.argv[1], progress=False)
    """
)


@pytest.mark.slow
@pytest.mark.parametrize("delay", [0.0, 0.7])
def test_killed_run_resumes_to_the_same_bits(uninterrupted, tmp_path, delay, same_run_files):
    """SIGKILL at an arbitrary moment after the first checkpoint (the run file has rows
    past the checkpoint then, or is in the middle of a write); resume cuts it back and
    finishes the same file."""
    import time

    from labquake.solver import resume
    from labquake.solver.drivers.fault import checkpoint_path

    path = tmp_path / "killed.nc"
    proc = subprocess.Popen([sys.executable, "-c", KILL_SCRIPT, str(path), repr(RESTART_SCENE)])
    ckpt = checkpoint_path(path)
    deadline = time.monotonic() + 120
    while not ckpt.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(delay)
    proc.kill()
    proc.wait()
    if proc.returncode == 0:
        pytest.skip("the run finished before it could be killed")
    assert ckpt.exists()
    ds = xr.open_dataset(path, engine="h5netcdf")  # readable up to its last flush
    assert ds.attrs["status"] == "running" and ds.sizes["time"] > 0
    ds.close()
    resume(path, progress=False)
    same_run_files(uninterrupted, path)


def test_profiles_bin_damage_and_the_time_averaged_shear_rate():
    from labquake.solver.output.profiles import FaultProfiles

    prof = FaultProfiles(1e-3, 1e-4)
    # grains spread symmetrically in each bin (so that bin means sit at the bin centres)
    z = np.repeat(prof.z, 50) + np.tile(np.linspace(-4e-5, 4e-5, 50), prof.z.size)
    area = np.ones(z.size)
    damage = np.where(np.abs(z) < 3e-4, 1.0, 0.0)
    # simple shear: the upper side moves along -t, 2 um per mm of z over 1 us: 2000 /s
    moved = -2e-3 * z
    dmg, rate = prof.measure(z, area, damage, moved, 1e-6)
    np.testing.assert_allclose(rate, 2000.0, rtol=1e-9)
    inside = np.abs(prof.z) < 2.5e-4
    assert np.all(dmg[inside] == 1.0) and np.all(dmg[np.abs(prof.z) > 3.5e-4] == 0.0)
    _, none = prof.measure(z, area, damage, moved, 0.0)  # first snapshot: no interval yet
    assert np.all(none == 0.0)


@pytest.mark.slow
def test_interface_and_grain_snapshots(short_run):
    from labquake.stats import damage_thickness, shear_thickness

    scene, path = short_run
    i = open_run(path, group="interface")
    assert i.sizes["snapshot"] >= 3 and np.all(np.diff(i.z.values) > 0)
    assert np.all((i.damage_profile.values >= 0) & (i.damage_profile.values <= 1))
    rate = i.shear_rate_profile.values[-1]
    # sliding localises in the middle of the layers, where the two surfaces meet
    assert np.abs(i.z.values[np.argmax(rate)]) < 2 * scene.grain_size
    assert 0 < shear_thickness(rate, i.z.values) <= 2 * scene.layer_thickness
    assert damage_thickness(i.damage_profile.values, i.z.values).shape == (i.sizes["snapshot"],)
    g = xr.open_dataset(path, group="grains", engine="h5netcdf")
    ptr = g.vertex_offset.values
    vx, vy = g.vertex_x.values[0], g.vertex_y.values[0]
    area = np.array([0.5 * abs(np.dot(vx[a:b], np.roll(vy[a:b], -1))
                               - np.dot(vy[a:b], np.roll(vx[a:b], -1)))
                     for a, b in itertools.pairwise(ptr)])  # fmt: skip
    np.testing.assert_allclose(area, g.area.values, rtol=1e-9)


def test_progress_lines_off_a_terminal(tmp_path, caplog, monkeypatch):
    import logging

    from labquake.solver.drivers.fault import FaultRunner

    scene = load_scene("demo", grain_size=100e-6, t_end=6.5e-6, isotropic_duration=6e-6,
                       fault_surface="flat")  # fmt: skip
    runner = FaultRunner(scene, tmp_path / "p.nc")
    monkeypatch.setattr(FaultRunner, "LOG_INTERVAL", 0.0)
    with caplog.at_level(logging.INFO, logger="labquake.solver"):
        runner.run_to(progress=True)
    lines = [r.getMessage() for r in caplog.records if "steps/s" in r.getMessage()]
    # with no interval, a line after every chunk of the loop (a history row) but the first,
    # from which the rate is measured
    chunks = runner.sim.steps // (runner.every * runner.hist_every)
    assert len(lines) >= chunks - 1 >= 4 and "events" in lines[-1] and "left" in lines[-1]
    caplog.clear()
    quiet = FaultRunner(scene, tmp_path / "q.nc")
    with caplog.at_level(logging.INFO, logger="labquake.solver"):
        quiet.run_to(progress=False)
    assert not [r for r in caplog.records if "steps/s" in r.getMessage()]


def test_the_rate_and_time_left_leave_out_the_first_chunk_s_compilation(tmp_path, caplog,
                                                                        monkeypatch):  # fmt: skip
    """The first chunk of a run holds numba's compilation (minutes on a cold cache): a rate
    averaged from the start projected a two-minute run to hours.  On a clock where the
    first chunk takes 1000 s and every later one 1 s, the lines say the later chunks'
    rate and the time left at it."""
    import logging

    from labquake.solver.drivers import _runner
    from labquake.solver.drivers.fault import FaultRunner

    scene = load_scene("demo", grain_size=100e-6, t_end=6.5e-6, isotropic_duration=6e-6,
                       fault_surface="flat")  # fmt: skip
    runner = FaultRunner(scene, tmp_path / "p.nc")
    monkeypatch.setattr(FaultRunner, "LOG_INTERVAL", 0.0)
    clock = {"now": 0.0, "calls": 0}
    progress = FaultRunner._progress

    def timed(self, stage):  # each chunk ends here: 1000 s for the first, 1 s after
        clock["calls"] += 1
        clock["now"] += 1000.0 if clock["calls"] == 1 else 1.0
        progress(self, stage)

    monkeypatch.setattr(FaultRunner, "_progress", timed)
    monkeypatch.setattr(_runner.wallclock, "perf_counter", lambda: clock["now"])
    with caplog.at_level(logging.INFO, logger="labquake.solver"):
        runner.run_to(progress=True)
    lines = [r.getMessage() for r in caplog.records if "steps/s" in r.getMessage()]
    chunk = runner.every * runner.hist_every
    assert len(lines) >= 4
    for line in lines:
        # a chunk a second (a stage's last chunk is shorter), not the ~7 steps/s of the
        # steps over the 1000 s of compilation
        rate = float(line.split("steps (")[1].split(" steps/s")[0])
        assert 0.85 * chunk <= rate <= chunk, line
        t = float(line.split("t = ")[1].split(" ")[0])
        left = float(line.split("about ")[1].split(" s left")[0])
        # the time to the end at about one chunk of simulated time per second
        assert left == pytest.approx((scene.t_end - t) / (rate * runner.sim.dt), abs=1.0)


@pytest.mark.slow
def test_a_checkpoint_another_run_file_owns_is_neither_deleted_nor_resumed_from(tmp_path):
    """``RUN.nc`` and ``RUN.h5`` share the checkpoint name ``RUN.checkpoint.h5``.  A new run
    at ``RUN.h5`` deleted the stopped ``RUN.nc``'s checkpoint (its only way to resume) and,
    stopped in turn, left its own there, from which ``resume("RUN.nc")`` continued the
    other run's state in ``RUN.nc`` and called it complete.  Now the new run is refused
    before it starts, and a resume from a checkpoint of another run (its run_id) is
    refused, with both files left as they were."""
    from labquake.solver import resume
    from labquake.solver.drivers.fault import checkpoint_path

    scene = load_scene("demo", **{**RESTART_SCENE, "t_end": 8e-6})
    first = simulate(scene, tmp_path / "c.nc", progress=False, stop_at=0.5e-6)
    ckpt = checkpoint_path(first)
    held = ckpt.read_bytes()
    with pytest.raises(FileExistsError, match=r"checkpoint of .*c\.nc.*another stem"):
        simulate(scene, tmp_path / "c.h5", progress=False, stop_at=0.5e-6)
    assert ckpt.read_bytes() == held and not (tmp_path / "c.h5").exists()
    # another run's checkpoint under this run's name: refused, nothing changed
    (tmp_path / "other").mkdir()
    other = simulate(scene, tmp_path / "other" / "c.nc", progress=False, stop_at=0.5e-6)
    ckpt.write_bytes(checkpoint_path(other).read_bytes())
    before = first.read_bytes()
    with pytest.raises(ValueError, match="belongs to another run"):
        resume(first, progress=False)
    assert first.read_bytes() == before
    # its own checkpoint back, written by another labquake version: it resumes, warned of,
    # and the run file says so
    ckpt.write_bytes(held)
    with h5py.File(ckpt, "a") as f:
        f.attrs["labquake_version"] = "0.0.1"
    with pytest.warns(UserWarning, match=r"checkpointed by labquake 0\.0\.1"):
        resume(first, progress=False, stop_at=1e-6)
    with xr.open_dataset(first, engine="h5netcdf") as ds:
        assert ds.attrs["status"] == "stopped" and "resumed_with_version" in ds.attrs
    # while a writer holds RUN.nc's checkpoint, a run at RUN.h5 (which would share it) waits
    # for no one: refused
    from labquake._paths import run_file_lock

    with run_file_lock(ckpt), pytest.raises(ValueError, match="being written by another"):
        simulate(scene, tmp_path / "c.h5", progress=False)


def test_a_station_spacing_longer_than_the_fault_is_refused_naming_the_key(tmp_path):
    """The scene accepted it and the run failed with "the two frontiers do not overlap",
    naming neither the key nor the value nor the limit."""
    scene = load_scene("demo", **{**RESTART_SCENE, "station_spacing": 1.0})
    with pytest.raises(ValueError, match=r"scene key 'station_spacing', by default the grain "
                                         r"size\) is 1.0 m; the frontiers face each other over "
                                         r"[0-9.e-]+ m of the fault"):
        simulate(scene, tmp_path / "run.nc", progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == []


@pytest.mark.slow
def test_a_run_begun_before_run_ids_resumes_and_gets_one(tmp_path):
    """A run file and checkpoint written by a labquake without run_ids (neither has one):
    the resume wrote ``run_id = None`` into its next checkpoint, which HDF5 refuses, so
    every such resume failed at its first checkpoint.  It resumes, and the run file gets a
    run_id that its checkpoints then carry."""
    from labquake.solver import resume
    from labquake.solver.drivers.fault import checkpoint_path

    scene = load_scene("demo", **{**RESTART_SCENE, "t_end": 8e-6})
    path = simulate(scene, tmp_path / "old.nc", progress=False, stop_at=0.5e-6)
    for f in (path, checkpoint_path(path)):
        with h5py.File(f, "a") as h5:
            for key in ("run_id", "run_file", "config_sha256"):
                if key in h5.attrs:
                    del h5.attrs[key]
    resume(path, progress=False, stop_at=1.5e-6)
    with h5py.File(path, "r") as h5, h5py.File(checkpoint_path(path), "r") as ck:
        assert h5.attrs["status"] == "stopped"
        assert len(h5.attrs["run_id"]) == 32 and ck.attrs["run_id"] == h5.attrs["run_id"]


@pytest.mark.slow
def test_a_resume_refuses_a_past_stop_and_names_a_damaged_file(tmp_path, capsys):
    """A resume with ``stop_at`` before its checkpoint ran on to the end, called the run
    stopped again and said nothing; a run file or checkpoint cut short gave h5py's
    traceback; ``--resume`` with ``-o`` or ``--overwrite`` ignored them."""
    from labquake.cli import main
    from labquake.solver import resume
    from labquake.solver.drivers.fault import checkpoint_path
    from labquake.solver.output.checkpoint import checkpoint_time

    scene = load_scene("demo", **{**RESTART_SCENE, "t_end": 8e-6})
    path = simulate(scene, tmp_path / "r.nc", progress=False, stop_at=0.5e-6)
    ckpt = checkpoint_path(path)
    t = checkpoint_time(ckpt)
    assert t >= 0.5e-6
    held = {p: p.read_bytes() for p in (path, ckpt)}
    for stop in (0.1e-6, t):
        with pytest.raises(ValueError, match=r"stop_at is [0-9.e-]+ s, at or before the time "
                                             r"of the checkpoint the run resumes from"):
            resume(path, progress=False, stop_at=stop)
    assert {p: p.read_bytes() for p in (path, ckpt)} == held
    for argv in (["-o", str(tmp_path / "elsewhere.nc")], ["--overwrite"]):
        assert main(["simulate", "--resume", str(path), *argv, "-q"]) == 2
        assert "give no -o and no --overwrite" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.checkpoint.h5", "r.nc"]
    # cut short (a full disk, a copy interrupted): named, nothing else touched
    cut = tmp_path / "cut"
    cut.mkdir()
    (cut / "r.nc").write_bytes(held[path][:3000])
    with pytest.raises(ValueError, match=r"run file '.*r\.nc' cannot be read as HDF5 .*: it is "
                                         r"damaged"):  # fmt: skip
        resume(cut / "r.nc", progress=False)
    (cut / "r.nc").write_bytes(held[path])
    checkpoint_path(cut / "r.nc").write_bytes(held[ckpt][:5000])
    with pytest.raises(ValueError, match=r"checkpoint '.*r\.checkpoint\.h5' cannot be read as "
                                         r"HDF5 .*the run cannot resume from it"):  # fmt: skip
        resume(cut / "r.nc", progress=False)
    assert (cut / "r.nc").read_bytes() == held[path]
