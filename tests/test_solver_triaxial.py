"""The triaxial scene on tiny samples: stages, measurements, energy, hard cases, run file."""

import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest
import xarray as xr

from labquake.solver import load_scene, simulate
from labquake.solver.contact.history import LAW_CZM
from labquake.solver.drivers.simulate import run_triaxial
from labquake.solver.experiments.triaxial import TriaxialRun, grain_damage

D = 720e-6


def tiny(**kw):
    base = dict(width=6 * D, height=12 * D, isotropic_duration=40e-6, history_interval=1e-6)
    base.update(kw)
    return load_scene("triaxial-small", **base)


def max_penetration(sim):
    c = sim.contacts
    n = c.n
    active = (c.lost[:n] == 0) | (c.law[:n] != LAW_CZM)
    return float(np.max(-c.dn[:n][active], initial=0.0))


def test_lateral_pressure_resultant_is_sigma3_times_height():
    run = TriaxialRun(tiny(sigma3=40e6, confinement="pressure"))
    sim = run.sim
    sim._forces()
    m = run.model
    # external-force category on the grains only (plates carry the axial confinement)
    fx = sim.body_fcat[: m.n_grains, 2, 0]
    x = m.body_q[: m.n_grains, 0]
    left = fx[x < 0.5 * run.scene.width].sum()
    right = fx[x >= 0.5 * run.scene.width].sum()
    assert left == pytest.approx(40e6 * run.scene.height, rel=1e-12)
    assert right == pytest.approx(-40e6 * run.scene.height, rel=1e-12)
    assert run.enclosed_area() == pytest.approx(run.scene.width * run.scene.height, rel=1e-12)


@pytest.fixture(scope="module", params=["membrane", "pressure"])
def damaging_run(request):
    return run_triaxial(
        tiny(sigma3=40e6, axial_strain_max=0.02, confinement=request.param), progress=False
    )


def test_isotropic_stage_reaches_sigma3_then_axial_loading(damaging_run):
    run, rec, snaps = damaging_run
    stage = np.array(rec["stage"])
    s1 = np.array(rec["sigma1"])
    iso_end = np.flatnonzero(stage == 0)[-1]
    assert s1[iso_end] == pytest.approx(40e6, rel=0.02)
    assert np.array(rec["axial_strain"])[-1] == pytest.approx(0.02, rel=1e-3)
    assert s1.max() > 3 * 40e6  # the sample carries a large deviatoric stress
    # a damaging run: bonds break
    assert rec["broken_fraction"][-1] > 0.02
    assert len(snaps["time"]) == run.scene.n_snapshots


def test_energy_balance_closes_within_one_percent_in_a_damaging_run(damaging_run):
    run, rec, _ = damaging_run
    ext = np.array(rec["external_work"])
    res = np.abs(np.array(rec["energy_residual"]))
    assert rec["damage_work"][-1] > 0.05 * ext[-1]  # damage is a real part of the budget
    assert res[-1] <= 0.01 * ext[-1]
    assert res.max() <= 0.01 * ext.max()
    assert run.sim.dropped_live == 0 and run.sim.stuck_walks == 0


def test_grain_damage_is_the_weighted_mean_of_bond_damage(damaging_run):
    run, rec, snaps = damaging_run
    sim = run.sim
    dmg = grain_damage(run.model, sim.bond_damage(), sim.node_bonded)
    assert np.all((dmg >= 0) & (dmg <= 1))
    assert dmg.max() > 0.5 and dmg.min() < 0.5
    np.testing.assert_allclose(snaps["damage"][-1], dmg)
    m, c = run.model, sim.contacts
    # by hand for one damaged grain, from the bonds still in the contact list: the node
    # record can only be larger (bonds whose contact was lost and dropped stay broken)
    g = int(np.argmax(dmg))
    num = den = 0.0
    for node in np.flatnonzero((m.node_body == g) & sim.node_bonded):
        sel = (c.node[: c.n] == node) & (c.bonded[: c.n] == 1)
        d = c.damage[: c.n][sel].max() if sel.any() else 1.0  # dropped: it was lost, D = 1
        assert sim.node_damage[node] == (d if sel.any() else sim.node_damage[node])
        num += m.node_weight[node] * d
        den += m.node_weight[node]
    assert dmg[g] == pytest.approx(num / den, rel=1e-12)
    # the broken fraction counts every initial bond, dropped ones included
    in_list = (c.bonded[: c.n] == 1).sum()
    assert sim.initial_bonds >= in_list
    assert rec["broken_fraction"][-1] == pytest.approx(
        (sim.node_damage[sim.node_bonded] >= 1).sum() / sim.initial_bonds, rel=1e-12
    )


@pytest.mark.slow
def test_hard_case_190_mpa_confinement():
    run, rec, _ = run_triaxial(
        tiny(sigma3=190e6, axial_strain_max=0.02, confinement="pressure"), progress=False
    )
    assert np.isfinite(rec["sigma1"]).all()
    # overlaps stay a small share of a grain (no blow-up): 0.054 d measured, at stresses
    # of up to sigma1 - sigma3 ~ 600 MPa (per-side weighting; shared: half that, < 0.05 d)
    assert max_penetration(run.sim) < 0.1 * D
    assert run.sim.dropped_live == 0 and run.sim.stuck_walks == 0
    # strength rises with confinement (Figure 2): the same sample at 120 MPa is weaker, and
    # at 190 MPa it fails late and progressively, beyond the paper's 0.9 % (Section II;
    # measured here at 1.7 %)
    _, rec120, _ = run_triaxial(
        tiny(sigma3=120e6, axial_strain_max=0.02, confinement="pressure"), progress=False
    )
    q190 = np.array(rec["sigma1"]) - 190e6
    q120 = np.array(rec120["sigma1"]) - 120e6
    assert q190.max() > 1.1 * q120.max()
    assert np.array(rec["axial_strain"])[np.argmax(q190)] > 0.009
    assert abs(rec["energy_residual"][-1]) <= 0.01 * rec["external_work"][-1]


@pytest.mark.slow
def test_hard_case_fast_fragmentation():
    # a plate 20x faster than Table 1 shatters the sample: fragments fly, nothing breaks down
    run, rec, _ = run_triaxial(
        tiny(sigma3=5e6, plate_velocity=20.0, axial_strain_max=0.05, confinement="pressure"),
        progress=False,
    )
    assert rec["broken_fraction"][-1] > 0.1
    assert np.isfinite(np.array(rec["kinetic_energy"])).all()
    speed = np.hypot(*run.model.body_v[: run.model.n_grains, :2].T)
    assert speed.max() > 5.0  # fast-moving fragments
    assert max_penetration(run.sim) < 0.05 * D
    assert run.sim.dropped_live == 0 and run.sim.stuck_walks == 0
    res = abs(rec["energy_residual"][-1])
    assert res <= 0.01 * rec["external_work"][-1]


def test_simulate_writes_a_valid_run_file(tmp_path):
    import xarray as xr

    from labquake.data_schema import run as run_schema

    scene = tiny(sigma3=5e6, axial_strain_max=0.004, n_snapshots=3)
    path = simulate(scene, tmp_path / "tri.nc", progress=False)
    assert path == tmp_path / "tri.nc"
    root = run_schema.open_run(path)
    assert root.attrs["source"] == "labquake.solver"
    assert float(root.attrs["sigma3"]) == 5e6
    assert "sigma3 = 5000000.0" in root.attrs["config"]
    h = run_schema.open_run(path, group="history")
    g = run_schema.open_run(path, group="grains")
    # CONTRACT.md's history list, then labquake's extras
    for name in ("sigma1", "sigma3", "axial_strain", "friction_apparent", "friction_fault",
                 "kinetic_energy", "strain_energy", "damping_work", "damage_work",
                 "external_work", "volumetric_strain", "differential_stress"):  # fmt: skip
        assert "units" in h[name].attrs and "long_name" in h[name].attrs
    assert h.friction_fault.isnull().all() and "no fault" in h.friction_fault.attrs["long_name"]
    # Eqs. 1-3 at the root's fault angle, by hand
    theta = np.radians(float(root.attrs["fault_angle_deg"]))
    assert np.degrees(theta) == pytest.approx(60.0)
    s1, s3 = h.sigma1.values, h.sigma3.values
    mu = (s1 - s3) / 2 * np.sin(2 * theta) / ((s1 + s3) / 2 + (s1 - s3) / 2 * np.cos(2 * theta))
    np.testing.assert_allclose(h.friction_apparent, mu, rtol=1e-12)
    assert h.friction_apparent.max() > 0.3  # the sample carried a deviatoric stress
    assert h.sizes["time"] > 10
    assert g.sizes["snapshot"] == 3 and g.sizes["grain"] > 50
    np.testing.assert_allclose(h.differential_stress, h.sigma1 - h.sigma3)
    plain = xr.open_dataset(path, engine="h5netcdf", group="grains")
    assert plain.damage.attrs["units"] == "1"


def test_a_crashed_run_leaves_a_readable_file(tmp_path, monkeypatch):
    from labquake.data_schema import run as run_schema
    from labquake.solver.experiments.triaxial import TriaxialRun

    scene = tiny(sigma3=5e6, axial_strain_max=0.004, n_snapshots=4)
    calls = {"n": 0}
    advance = TriaxialRun.advance

    def failing_advance(self, n):
        calls["n"] += 1
        if self.stage != "isotropic" and calls["n"] > 40:
            raise KeyboardInterrupt  # a user's Ctrl-C halfway through the axial stage
        return advance(self, n)

    monkeypatch.setattr(TriaxialRun, "advance", failing_advance)
    with pytest.raises(KeyboardInterrupt):
        simulate(scene, tmp_path / "tri.nc", progress=False)
    root = run_schema.open_run(tmp_path / "tri.nc")
    assert root.attrs["status"] == "failed: KeyboardInterrupt: "
    h = run_schema.open_run(tmp_path / "tri.nc", group="history")
    g = run_schema.open_run(tmp_path / "tri.nc", group="grains")
    assert h.sizes["time"] > 10 and 1 <= g.sizes["snapshot"] < 4
    assert np.isfinite(h.sigma1).all()
    monkeypatch.setattr(TriaxialRun, "advance", advance)
    # the failed run is not replaced unless asked
    with pytest.raises(FileExistsError, match=r"status 'failed: KeyboardInterrupt: '"):
        simulate(scene, tmp_path / "tri.nc", progress=False)
    # nor while this process holds it open: said so, the file and its checkpoint kept
    checkpoint = tmp_path / "tri.checkpoint.h5"
    assert checkpoint.is_file()
    with pytest.raises(OSError, match="this process holds it open"):
        simulate(scene, tmp_path / "tri.nc", progress=False, overwrite=True)
    assert checkpoint.is_file()
    for ds in (root, h, g):
        ds.close()
    assert run_schema.open_run(tmp_path / "tri.nc").attrs["status"].startswith("failed")
    failed_id = run_schema.open_run(tmp_path / "tri.nc").attrs["run_id"]
    simulate(scene, tmp_path / "tri.nc", progress=False, overwrite=True)
    with h5py.File(checkpoint) as f:  # the new run's, not the replaced run's
        assert f.attrs["run_id"] == run_schema.open_run(tmp_path / "tri.nc").attrs["run_id"]
        assert f.attrs["run_id"] != failed_id
    assert run_schema.open_run(tmp_path / "tri.nc").attrs["status"] == "complete"


def test_t_end_stops_the_run_before_the_strain_limit():
    scene = tiny(isotropic_duration=20e-6, axial_strain_max=0.01, t_end=30e-6)
    _, records, _ = run_triaxial(scene, progress=False)
    assert records["time"][-1] == pytest.approx(30e-6, abs=scene.time_step)
    assert records["axial_strain"][-1] < 0.01


# a triaxial run with checkpoints in both stages: the isotropic stage (20 us at most, 5 us
# at least) checkpointed at its thirds, the axial one at its three snapshots
RESTART = dict(sigma3=5e6, isotropic_duration=20e-6, axial_strain_max=0.003, n_snapshots=3)


@pytest.fixture(scope="module")
def uninterrupted_triaxial(tmp_path_factory):
    return simulate(tiny(**RESTART), tmp_path_factory.mktemp("tri") / "whole.nc",
                    progress=False)  # fmt: skip


def test_triaxial_run_file_streams_without_a_fault(uninterrupted_triaxial):
    """The run file the triaxial runner streams: no root rows (no fault), the history and
    the grain snapshots with their polygons, every variable with units."""
    with h5py.File(uninterrupted_triaxial) as f:
        assert "time" not in f and "x" not in f and "slip_rate" not in f
        assert f.attrs["status"] == "complete" and f.attrs["stuck_walks"] == 0
        g = f["grains"]
        ptr = g["vertex_offset"][()]
        assert g["vertex_x"].shape == (3, ptr[-1]) and ptr.size == g["x"].shape[1] + 1
        # each grain's centroid lies within its polygon's bounding box, snapshot by snapshot
        vx, x = g["vertex_x"][()], g["x"][()]
        lo = np.minimum.reduceat(vx, ptr[:-1], axis=1)
        hi = np.maximum.reduceat(vx, ptr[:-1], axis=1)
        assert ((lo < x) & (x < hi)).all()
    h = xr.open_dataset(uninterrupted_triaxial, engine="h5netcdf", group="history")
    assert all("units" in h[v].attrs for v in h.variables)
    stage = h.stage.values
    assert stage[0] == 0 and stage[-1] == 1 and np.all(np.diff(stage) >= 0)
    # the first snapshot is the axial stage's reference state, the last its end
    snap = xr.open_dataset(uninterrupted_triaxial, engine="h5netcdf", group="grains")
    assert snap.snapshot_time[0] == pytest.approx(h.time.values[stage == 0][-1])
    assert snap.snapshot_time[-1] == h.time[-1]
    assert h.axial_strain.values[-1] == pytest.approx(0.003, rel=1e-3)


def test_stopped_and_resumed_triaxial_run_is_bitwise_the_uninterrupted_one(
    uninterrupted_triaxial, tmp_path, monkeypatch, same_run_files
):
    """Stopped in the isotropic stage, then in the axial one, resumed to the end, its
    history written 3 rows at a time (256 uninterrupted): the same file, bit for bit."""
    from labquake.solver import resume
    from labquake.solver.drivers.triaxial import TriaxialRunner

    monkeypatch.setattr(TriaxialRunner, "HISTORY_BLOCK", 3)
    path = simulate(tiny(**RESTART), tmp_path / "stopped.nc", progress=False, stop_at=4.2e-6)
    with h5py.File(path) as f:
        assert f.attrs["status"] == "stopped"
        # (at the end of the history row's chunk that reaches it)
        t_stop = f["history"]["time"][-1]
        assert f["history"]["stage"][-1] == 0 and 4.2e-6 <= t_stop < 4.2e-6 + 1.01e-6
    with pytest.raises(ValueError, match="at or before the time of the checkpoint"):
        resume(path, stop_at=t_stop, progress=False)
    with h5py.File(tmp_path / "stopped.checkpoint.h5") as f:
        assert f.attrs["stage"] == "isotropic"
    t_axial = float(xr.open_dataset(uninterrupted_triaxial, engine="h5netcdf",
                                    group="grains").snapshot_time[1])  # fmt: skip
    resume(path, stop_at=t_axial + 0.5e-6, progress=False)
    with h5py.File(tmp_path / "stopped.checkpoint.h5") as f:
        assert f.attrs["stage"] == "axial" and f.attrs["status"] == "stopped"
    resume(path, progress=False)
    with h5py.File(path) as f:
        assert f.attrs["status"] == "complete"
    same_run_files(uninterrupted_triaxial, path)


KILL_TRIAXIAL = textwrap.dedent(
    """
    import sys
    from labquake.solver import load_scene, simulate
    scene = load_scene("triaxial-small", **eval(sys.argv[2]))
    simulate(scene, sys.argv[1], progress=False)
    """
)


@pytest.mark.slow
def test_killed_triaxial_run_resumes_to_the_same_bits(uninterrupted_triaxial, tmp_path,
                                                      same_run_files):  # fmt: skip
    """SIGKILL after the first checkpoint (rows past it in the file, or a write cut
    short); resume cuts the file back and finishes it as the uninterrupted run did."""
    import time

    from labquake.solver import resume

    path = tmp_path / "killed.nc"
    keys = dict(width=6 * D, height=12 * D, history_interval=1e-6, **RESTART)
    proc = subprocess.Popen([sys.executable, "-c", KILL_TRIAXIAL, str(path), repr(keys)])
    ckpt = tmp_path / "killed.checkpoint.h5"
    deadline = time.monotonic() + 120
    while not ckpt.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    time.sleep(0.3)
    proc.kill()
    proc.wait()
    if proc.returncode == 0:
        pytest.skip("the run finished before it could be killed")
    assert ckpt.exists()
    with h5py.File(path) as f:
        assert f.attrs["status"] == "running"
    resume(path, progress=False)
    same_run_files(uninterrupted_triaxial, path)


def test_a_triaxial_run_stopped_before_its_first_checkpoint_says_so(tmp_path, monkeypatch):
    from labquake.solver import resume

    calls = {"n": 0}
    advance = TriaxialRun.advance

    def failing_advance(self, n):
        calls["n"] += 1
        if calls["n"] > 2:  # 2 us into a 20 us isotropic stage: before its first third
            raise KeyboardInterrupt
        return advance(self, n)

    monkeypatch.setattr(TriaxialRun, "advance", failing_advance)
    with pytest.raises(KeyboardInterrupt):
        simulate(tiny(**RESTART), tmp_path / "early.nc", progress=False)
    monkeypatch.setattr(TriaxialRun, "advance", advance)
    with pytest.raises(FileNotFoundError, match=r"before its first checkpoint \(6.67e-06 s "
                       r"into the isotropic stage, isotropic_duration / n_snapshots, or the axial "
                       r"stage's start if sooner\)"):
        resume(tmp_path / "early.nc", progress=False)


def test_a_stop_the_triaxial_run_never_reaches_is_refused_or_said(tmp_path):
    """A stop at or after the run's latest end (its whole isotropic stage, then the axial
    strain at the plate's velocity) is refused before anything is written; one after the
    end of a run whose isotropic stage came to rest sooner is said when the run ends."""
    scene = tiny(**{**RESTART, "isotropic_duration": 60e-6})  # (at rest after ~36 us)
    latest = 60e-6 + 0.003 * scene.height / scene.plate_velocity
    with pytest.raises(ValueError, match=r"at or after the latest end of the run, "
                       r"8\.5\d*e-05 s \(isotropic_duration \+ axial_strain_max"):
        simulate(scene, tmp_path / "late.nc", progress=False, stop_at=latest)
    assert not (tmp_path / "late.nc").exists()
    with pytest.warns(UserWarning, match=r"came after the run's end at t = .*: the run is "
                      "complete"):
        simulate(scene, tmp_path / "late.nc", progress=False, stop_at=latest - 10e-6)
    with h5py.File(tmp_path / "late.nc") as f:
        assert f.attrs["status"] == "complete"
        assert f["history"]["time"][-1] < latest - 10e-6  # (it came to rest sooner)
