"""labquake sweep: campaign files, run ids, and a killed run resumed to the same bits."""

import os
import signal
import subprocess
import sys
import threading
import time
import types
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr

from labquake.sweep import load_campaign, make_run_id, resolve_scenes, sweep

# a tiny sawcut (about 3 s of simulation on one core): 100 um grains on a flat cut, 10 us,
# a checkpoint every microsecond of simulated time
TINY = """
scene = "demo"
[overrides]
grain_size = 100e-6
fault_surface = "flat"
isotropic_duration = 2e-6
t_end = 10e-6
snapshot_interval = 1e-6
[grid]
seed = [0, 1]
[detect]
threshold = 0.05   # the fault is locked this early: 5 x the loading velocity finds nothing
"""


def _campaign(tmp_path, text, name="campaign.toml"):
    path = tmp_path / name
    path.write_text(text)
    return path


# -- the campaign file --------------------------------------------------------------------------
def test_grid_product_gives_the_runs_in_file_order(tmp_path):
    c = load_campaign(_campaign(tmp_path, """
        scene = "demo"
        [overrides]
        t_end = 4e-5
        [grid]
        sigma3 = [45e6, 90e6, 180e6]
        seed = [0, 1]
    """))  # fmt: skip
    ids = [r.run_id for r in c.runs]
    assert ids == [f"sigma3={s}_seed={k}" for s in ("4.5e+07", "9e+07", "1.8e+08") for k in (0, 1)]
    assert c.runs[3].overrides == {"t_end": 4e-5, "sigma3": 90e6, "seed": 1}
    assert c.name == "campaign" and c.threshold_factor == 5.0 and c.threshold is None
    scenes = resolve_scenes(c)
    assert scenes["sigma3=1.8e+08_seed=1"].sigma3 == 180e6
    assert scenes["sigma3=1.8e+08_seed=1"].seed == 1


def test_run_ids_are_readable_exact_and_safe():
    assert make_run_id({}) == "run"
    assert make_run_id({"sigma3": 45e6, "seed": 0}) == "sigma3=4.5e+07_seed=0"
    # %g would round 1.2345678e-5 to 1.23457e-05: the exact repr instead
    assert make_run_id({"t_end": 1.2345678e-5}) == "t_end=1.2345678e-05"
    assert make_run_id({"fault_surface": "flat", "corotational": True}) == (
        "fault_surface=flat_corotational=true"
    )
    assert make_run_id({"scene": "scenes/my scene.toml"}) == "scene=my-scene"
    long = make_run_id({f"key{i}": 1.0 + i / 7 for i in range(12)})
    assert len(long) == 120 and long[-9] == "~"
    assert long != make_run_id({f"key{i}": 1.0 + i / 7 for i in range(13)})


def test_explicit_runs_and_a_scene_path_beside_the_campaign(tmp_path):
    (tmp_path / "scenes").mkdir()
    (tmp_path / "scenes" / "mine.toml").write_text('kind = "sawcut"\nname = "mine"\n')
    c = load_campaign(_campaign(tmp_path, """
        scene = "scenes/mine.toml"
        [[runs]]
        sigma3 = 45e6
        [[runs]]
        sigma3 = 90e6
        plate_velocity = 1.0
        [grid]
        seed = [3]
        [detect]
        threshold = 2.5
    """))  # fmt: skip
    assert [r.run_id for r in c.runs] == ["sigma3=4.5e+07_seed=3",
                                          "sigma3=9e+07_plate_velocity=1_seed=3"]  # fmt: skip
    assert c.runs[0].scene == str((tmp_path / "scenes" / "mine.toml").resolve())
    assert c.threshold == 2.5
    assert resolve_scenes(c)["sigma3=9e+07_plate_velocity=1_seed=3"].plate_velocity == 1.0


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('scene = "demo"\nsigma3 = 1.0', "unknown key 'sigma3'"),
        ("[grid]\nseed = [0]", "key 'scene' is missing"),
        ('scene = "demo"\n[grid]\nseed = 3', "[grid] key 'seed' is 3; expected a non-empty list"),
        ('scene = "demo"\n[grid]\nseed = []', "[grid] key 'seed' is []"),
        ('scene = "demo"\n[grid]\nseed = [1, 1]', "[grid] key 'seed' lists 1 more than once"),
        ('scene = "demo"\n[overrides]\nseed = 1\n[grid]\nseed = [0, 2]',
         "key 'seed' is both in [overrides] and in [grid]"),
        ('scene = "demo"\n[grid]\nt_end = [4e-5, 4.0e-5]', "lists 4e-05 more than once"),
        # one value in two types (ids 'sigma3=45000000', 'sigma3=4.5e+07': one scene)
        ('scene = "demo"\n[grid]\nsigma3 = [45000000, 45e6, 90e6]',
         "lists 45000000 more than once (items 0 and 1, 45000000 and 45000000.0)"),
        ('scene = "demo"\n[grid]\nscene = ["a/x.toml", "b/x.toml"]',
         "items 0 and 1 ('a/x.toml' and 'b/x.toml') would both name their run scene=x"),
        ('scene = "demo"\n[detect]\nthreshold_factr = 2', "unknown [detect] key 'threshold_factr'"),
        ('scene = "demo"\n[detect]\nthreshold = -1', "[detect] key 'threshold' is -1"),
        ('scene = "demo"\noverrides = 3', "'overrides' is 3; expected a table"),
        ('scene = "demo"\n[overrides]\nsigma3 = [1, 2]', "[overrides] key 'sigma3'"),
        ("scene = ", "not valid TOML"),
    ],
)  # fmt: skip
def test_bad_campaigns_are_refused_naming_the_key(tmp_path, text, message):
    with pytest.raises(ValueError) as info:
        load_campaign(_campaign(tmp_path, text))
    assert message in str(info.value)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('scene = "demo"\n[grid]\nsigma = [1e6, 2e6]', "run 'sigma=1e+06': "),
        ('scene = "demo"\n[grid]\nseed = [0, "x"]', "run 'seed=x': "),
        (
            'scene = "triaxial-small"\n[[runs]]\nsigma3 = 5e6\n[[runs]]\nscene = "demo"',
            "run 'scene=demo': scene 'demo' is a sawcut scene, run 'sigma3=5e+06''s a "
            "triaxial one; a campaign runs fault scenes (kind 'sawcut' or 'shear': slip "
            "events) or triaxial ones (a peak strength), not both",
        ),
        ('scene = "demoo"', "did you mean 'demo'"),
        ('scene = "triaxial-small"\n[detect]\nthreshold = 0.1',
         "[detect] sets the detection of slip events; a campaign of triaxial runs has none"),
        # two runs of one scene: the same bits twice, its events counted twice
        ('scene = "demo"\n[[runs]]\nseed = 1\n[[runs]]\nseed = 1\nt_end = 1.45e-4',
         "resolve to the same scene"),
    ],
)
def test_every_run_s_scene_is_checked_before_any_work(tmp_path, text, message):
    out = tmp_path / "out"
    with pytest.raises(ValueError) as info:
        sweep(_campaign(tmp_path, text), out)
    assert message in str(info.value)
    assert not out.exists()


def test_shear_scenes_resolve_like_sawcut_ones():
    c = load_campaign('scene = "shear"\n[grid]\nnormal_stress = [40e6, 60e6]\n', text=True)
    scenes = resolve_scenes(c)
    assert list(scenes) == ["normal_stress=4e+07", "normal_stress=6e+07"]
    assert [(s.kind, s.normal_stress) for s in scenes.values()] == [("shear", 40e6),
                                                                    ("shear", 60e6)]  # fmt: skip
    # a shear key on the shear scene is checked as for any scene
    bad = load_campaign('scene = "shear"\n[overrides]\nsigma3 = 4e7\n', text=True)
    with pytest.raises(ValueError, match=r"run 'run': .*'sigma3'"):
        resolve_scenes(bad)


@pytest.mark.parametrize(
    ("scheduler", "error", "message"),
    [
        (8786, TypeError, r"scheduler is 8786 \(int\); expected the address of a running Dask "
         r"scheduler \(a str, e.g. 'tcp://host:8786'\) or a distributed.Client$"),
        (Path("tcp:/host"), TypeError, r"scheduler is PosixPath\('tcp:/host'\) \(PosixPath\)"),
        (types.SimpleNamespace(scheduler_address="tcp://a:1"), TypeError,
         r"or a distributed.Client; for a cluster, pass cluster.scheduler_address or "
         r"Client\(cluster\)$"),
        ("  ", ValueError, r"scheduler is '  '; expected the address of a running Dask"),
    ],
)  # fmt: skip
def test_a_scheduler_that_is_neither_address_nor_client_is_refused(tmp_path, scheduler, error,
                                                                   message):  # fmt: skip
    out = tmp_path / "out"
    with pytest.raises(error, match=message):
        sweep(_campaign(tmp_path, TINY), out, scheduler=scheduler, progress=False)
    assert not out.exists()


def test_a_sweep_says_once_that_its_workers_compile(capsys):
    """The workers' numba compiles kernels a sweep's client says in one line, once, whatever
    the number of workers and runs that compile; the workers print nothing; -q: nothing."""
    from distributed import Client, LocalCluster

    from labquake.sweep import _compile_notice, _report_compiling

    def task(i, topic):
        import numba

        with _report_compiling(topic, f"run{i}"):
            kernel = numba.njit(lambda x: x + i)  # a new kernel: compiled here, not cached
            return kernel(1) + kernel(1.5)

    notice = "labquake sweep: numba is compiling labquake's kernels in the workers"
    with (LocalCluster(n_workers=2, threads_per_worker=1, processes=False,
                       dashboard_address=None) as cluster, Client(cluster) as client):  # fmt: skip
        for enabled, topic in ((True, "compiling-a"), (False, "compiling-b")):
            with _compile_notice(client, topic, enabled):
                assert client.gather(client.map(task, range(4), topic=topic, pure=False)) == [
                    2.5, 4.5, 6.5, 8.5]  # fmt: skip
                deadline = time.monotonic() + 20
                while len(client.get_events(topic)) < 4 and time.monotonic() < deadline:
                    time.sleep(0.05)  # every task told the scheduler ...
                time.sleep(0.5)  # ... and the client heard it
            assert len(client.get_events(topic)) == 4
            captured = capsys.readouterr()
            lines = (captured.err + captured.out).splitlines()
            assert lines == ([f"{notice} (they are not in its cache: the first run after an "
                              "install or a change of them); this takes a few minutes, once"]
                             if enabled else []), lines  # fmt: skip
    # outside a worker (a test calling run_task itself) nothing is reported or printed
    with _report_compiling("compiling-c", "run"):
        import numba

        assert numba.njit(lambda x: 2 * x)(2) == 4
    assert capsys.readouterr().err == ""


def test_console_script_reports_a_bad_campaign_in_one_line(tmp_path):
    path = _campaign(tmp_path, 'scene = "demo"\n[grid]\nsigma33 = [45e6]\n')
    proc = subprocess.run(
        [sys.executable, "-m", "labquake.cli", "sweep", str(path), "-o", str(tmp_path / "o")],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2, proc.stderr
    assert "sigma33" in proc.stderr and "did you mean 'sigma3'" in proc.stderr
    assert "Traceback" not in proc.stderr
    assert not (tmp_path / "o").exists()


def test_one_sweep_per_folder_at_a_time(tmp_path):
    from labquake.sweep import _folder_lock

    out = tmp_path / "out"
    out.mkdir()
    with _folder_lock(out), pytest.raises(ValueError, match="another labquake sweep"):
        sweep(_campaign(tmp_path, TINY), out, n_workers=1, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["runs"]  # (the lock file went with it)


def test_a_folder_of_another_campaign_is_refused_unless_asked(tmp_path):
    """Another grid into a folder that holds a campaign would replace its summary,
    catalogue and report: refused before any work, naming what differs; the same campaign
    spelled otherwise is the same campaign."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "campaign.toml").write_text(TINY)
    other = _campaign(tmp_path, TINY.replace("seed = [0, 1]", "seed = [2]"), "other.toml")
    with pytest.raises(ValueError, match=r"holds another campaign \(its campaign.toml "
                       r"differs in \['grid'\]\).* pass --overwrite"):  # fmt: skip
        sweep(other, out, n_workers=1, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["campaign.toml"]
    assert (out / "campaign.toml").read_text() == TINY
    from labquake.sweep import _check_campaign

    respelled = load_campaign(_campaign(tmp_path, TINY.replace("seed = [0, 1]",
                                                                 "seed = [ 0,1 ]  # again")))
    # the same campaign: no error, and nothing it replaces; another, with overwrite: it
    # says so (the sweep then removes the other's report before its runs)
    assert _check_campaign(out, respelled, overwrite=False) is False
    assert _check_campaign(out, load_campaign(other), overwrite=True) is True


# -- a sweep with a killed worker ---------------------------------------------------------------


def _kill_worker_of(run_file: Path, found: dict, deadline: float):
    """SIGKILL the child process (a Dask worker) that has ``run_file`` open, once the run's
    first checkpoint exists."""
    import psutil

    ckpt = run_file.with_name(run_file.stem + ".checkpoint.h5")
    me = psutil.Process()
    target = str(run_file.resolve())
    while time.monotonic() < deadline and "pid" not in found:
        if ckpt.exists():
            time.sleep(0.3)  # a few steps past the checkpoint: resume cuts them back
            for child in me.children(recursive=True):
                try:
                    if any(f.path == target for f in child.open_files()):
                        found["pid"] = child.pid
                        os.kill(child.pid, signal.SIGKILL)
                        return
                except (psutil.NoSuchProcess, psutil.AccessDenied, OSError):
                    continue
        time.sleep(0.02)


@pytest.mark.slow
def test_killed_worker_s_run_is_resumed_by_the_next_sweep_to_the_same_bits(
    tmp_path, same_run_files
):
    from distributed import LocalCluster

    from labquake.catalog import read_quakeml
    from labquake.data_schema import read_catalog, validate_catalog

    campaign = _campaign(tmp_path, TINY)
    out = tmp_path / "swept"
    victim = out / "runs" / "seed=1" / "run.nc"
    found = {}
    killer = threading.Thread(target=_kill_worker_of,
                              args=(victim, found, time.monotonic() + 60), daemon=True)  # fmt: skip
    killer.start()
    first = sweep(campaign, out, n_workers=2, progress=False, report=False)  # LocalCluster
    killer.join()
    if "pid" not in found:
        pytest.skip("the run finished before its worker could be killed")
    s = first.summary.set_index("run_id")
    assert s.loc["seed=0", "status"] == "complete", s.loc["seed=0", "error"]
    assert s.loc["seed=1", "status"] == "failed" and s.loc["seed=1", "action"] == "killed"
    assert "KilledWorker" in s.loc["seed=1", "error"]
    assert first.failed == ["seed=1"]
    on_disk = pd.read_csv(out / "summary.csv").set_index("run_id")
    assert "KilledWorker" in on_disk.loc["seed=1", "error"]
    with xr.open_dataset(victim, engine="h5netcdf") as ds:
        assert ds.attrs["status"] == "running" and ds.sizes["time"] > 0
    assert set(read_catalog(out / "catalog.csv")["run_id"]) <= {"seed=0"}  # complete runs only
    mtime = (out / "runs" / "seed=0" / "run.nc").stat().st_mtime_ns

    # the next call, here on a cluster of our own (--scheduler), resumes the killed run and
    # skips the finished one; then the same campaign undisturbed, for reference
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:  # fmt: skip
        second = sweep(campaign, out, scheduler=cluster.scheduler_address, progress=False)
        ref = sweep(campaign, tmp_path / "ref", scheduler=cluster.scheduler_address,
                    progress=False, report=False)  # fmt: skip
    assert ref.failed == [] and list(ref.summary["action"]) == ["simulated", "simulated"]
    s = second.summary.set_index("run_id")
    assert list(s["status"]) == ["complete", "complete"], list(s["error"])
    assert s.loc["seed=0", "action"] == "skipped" and s.loc["seed=1", "action"] == "resumed"
    assert (out / "runs" / "seed=0" / "run.nc").stat().st_mtime_ns == mtime
    # the report across the runs: one column per run, beside the paper's
    table = pd.read_csv(out / "report" / "report.csv")
    assert {"seed=0", "seed=1"} <= set(table.columns), list(table.columns)
    assert not (out / "report" / "error.txt").exists()
    assert s.loc["seed=1", "wall_time_total"] > s.loc["seed=1", "wall_time"]  # both calls
    for run_id in ("seed=0", "seed=1"):
        same_run_files(
            tmp_path / "ref" / "runs" / run_id / "run.nc",
            out / "runs" / run_id / "run.nc",
            groups=(None, "history", "grains", "interface"),
        )
    # the catalogues and statistics are the undisturbed ones too
    cat, cat_ref = read_catalog(out / "catalog.csv"), read_catalog(tmp_path / "ref" / "catalog.csv")
    pd.testing.assert_frame_equal(cat, cat_ref)
    validate_catalog(cat, families=True)
    assert cat.attrs["runs"] == ["seed=0", "seed=1"] and len(cat) > 0
    # (a short run may catalogue no event at the default rule: only its own rows appear)
    assert set(cat["run_id"]) <= {"seed=0", "seed=1"}
    for run_id in ("seed=0", "seed=1"):
        own = read_catalog(out / "runs" / run_id / "events.csv")
        assert (cat["run_id"] == run_id).sum() == len(own)
    for run_id, part in cat.groupby("run_id"):
        own = read_catalog(out / "runs" / run_id / "events.csv")
        np.testing.assert_array_equal(part["run_event_id"], own["event_id"])
        np.testing.assert_array_equal(part["moment"], own["moment"])
    pd.testing.assert_frame_equal(read_quakeml(out / "catalog.xml"), cat)
    pd.testing.assert_frame_equal(pd.read_csv(out / "statistics.csv"),
                                  pd.read_csv(tmp_path / "ref" / "statistics.csv"))  # fmt: skip
    stats = second.statistics
    assert list(stats["key"]) == ["all", "seed", "seed"]
    assert stats.loc[0, "n_events"] == len(cat) == int(s["n_events"].sum())

    # a campaign changed under finished runs is refused before any work
    changed = _campaign(tmp_path, TINY.replace("t_end = 10e-6", "t_end = 12e-6"), "changed.toml")
    with pytest.raises(ValueError, match=r"made from another scene \(keys \['t_end'\]"):
        sweep(changed, out, progress=False)


# -- a shear campaign on a client of the caller's ------------------------------------------------

# the bundled periodic shear scene, reduced (80 grains, 4 us: about 6 s on one core)
TINY_SHEAR = """
scene = "shear"
[overrides]
grain_size = 100e-6
isotropic_duration = 1e-6
t_end = 4e-6
snapshot_interval = 1e-6
[detect]
threshold = 0.05
"""


@pytest.mark.slow
def test_a_shear_campaign_runs_on_a_client_of_the_caller_s_and_is_reported(tmp_path):
    from distributed import Client, LocalCluster

    from labquake.data_schema import open_run, read_catalog

    out = tmp_path / "swept"
    with (LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                       dashboard_address=None) as cluster, Client(cluster) as client):  # fmt: skip
        result = sweep(_campaign(tmp_path, TINY_SHEAR), out, scheduler=client, progress=False)
        # the caller's client is used, not closed: it still runs work
        assert client.status == "running" and client.submit(sum, [1, 2]).result() == 3
    assert result.n_workers == 1
    s = result.summary.set_index("run_id")
    assert s.loc["run", "status"] == "complete", s.loc["run", "error"]
    assert s.loc["run", "scene"] == "shear" and s.loc["run", "action"] == "simulated"
    run_file = out / "runs" / "run" / "run.nc"
    with open_run(run_file) as root, open_run(run_file, group="history") as history:
        assert root.attrs["scene"] == "shear" and root.attrs["status"] == "complete"
        assert "shear_stress_applied" in history  # the shear run's own loading
        assert s.loc["run", "simulated_time"] == float(history["time"][-1])
    events = read_catalog(out / "runs" / "run" / "events.csv")
    assert s.loc["run", "n_events"] == len(events) == len(read_catalog(out / "catalog.csv"))
    # the report across runs works on a shear run's file
    assert not (out / "report" / "error.txt").exists()
    table = pd.read_csv(out / "report" / "report.csv").set_index("key")
    assert table.loc["scene", "run"] == "shear"


# a calibration campaign on the tiny triaxial sample of tests/test_solver_triaxial.py (a few
# seconds a run): its peak strength at two confinements, each past its peak at 1.5 %
TINY_TRIAXIAL = """
scene = "triaxial-small"
[overrides]
width = 4.32e-3
height = 8.64e-3
isotropic_duration = 20e-6
history_interval = 1e-6
axial_strain_max = 0.015
n_snapshots = 2
[grid]
sigma3 = [5e6, 40e6]
"""


def test_a_triaxial_campaign_gives_each_run_s_peak_and_their_envelope(tmp_path):
    import math

    from distributed import Client, LocalCluster

    from labquake.data_schema import open_run
    from labquake.sweep import format_summary

    out = tmp_path / "calibration"
    campaign = _campaign(tmp_path, TINY_TRIAXIAL)
    with (LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                       dashboard_address=None) as cluster, Client(cluster) as client):  # fmt: skip
        result = sweep(campaign, out, scheduler=client, progress=False)
        again = sweep(campaign, out, scheduler=client, progress=False)
    s = result.summary.set_index("run_id")
    assert list(s["status"]) == ["complete", "complete"], list(s["error"])
    for run_id, sigma3 in (("sigma3=5e+06", 5e6), ("sigma3=4e+07", 40e6)):
        # each run's peak, found here in its run file's history by hand
        with open_run(out / "runs" / run_id / "run.nc", group="history") as h:
            axial = h.where(h.stage == 1, drop=True)
            q = (axial.sigma1 - axial.sigma3).values
            i = int(np.argmax(q))
            row = s.loc[run_id]
            assert row["peak_differential_stress"] == q[i]
            assert row["peak_sigma1"] == axial.sigma1.values[i]
            assert row["peak_sigma3"] == sigma3
            assert row["axial_strain_at_peak"] == axial.axial_strain.values[i]
            assert row["volumetric_strain_at_peak"] == axial.volumetric_strain.values[i]
            assert row["simulated_time"] == h.time.values[-1]
            assert row["peak_reached"] and q[i + 1:].min() < 0.95 * q[i]  # failed, then on
    q = s["peak_differential_stress"]
    assert q["sigma3=4e+07"] > q["sigma3=5e+06"] > 0  # stronger under confinement
    assert "n_events" not in s and result.catalogue is None
    assert not (out / "catalog.csv").exists()
    # the triaxial report: a column per run, named by its run id, and the runs together
    table = pd.read_csv(out / "report" / "report.csv").set_index("key")
    for run_id in ("sigma3=5e+06", "sigma3=4e+07"):
        assert float(table.loc["peak_stress", run_id]) == pytest.approx(
            1e-6 * s.loc[run_id, "peak_differential_stress"], rel=1e-12)  # fmt: skip
    assert (out / "report" / "envelope.png").stat().st_size > 0
    assert not (out / "report" / "error.txt").exists()
    # the envelope through the two peaks, by hand: the line sigma1 = ucs + k sigma3
    s1 = s["peak_sigma1"]
    k = (s1["sigma3=4e+07"] - s1["sigma3=5e+06"]) / 35e6
    ucs = s1["sigma3=5e+06"] - 5e6 * k
    phi = math.asin((k - 1) / (k + 1))
    st = pd.read_csv(out / "statistics.csv")
    row = st[st["key"] == "all"].iloc[0]
    assert row["n_runs"] == row["n_peaks"] == 2
    assert row["friction_angle_deg"] == pytest.approx(math.degrees(phi), rel=1e-9)
    assert row["ucs"] == pytest.approx(ucs, rel=1e-9)
    assert row["cohesion"] == pytest.approx(ucs * (1 - math.sin(phi)) / (2 * math.cos(phi)),
                                            rel=1e-9)  # fmt: skip
    assert row["peak_differential_stress_mean"] == pytest.approx(q.mean(), rel=1e-12)
    assert row["peak_differential_stress_std"] == pytest.approx(q.std(ddof=1), rel=1e-12)
    md = (out / "report" / "report.md").read_text(encoding="utf-8")
    assert f"friction angle φ = {row['friction_angle_deg']:.2f}°" in md
    each = st[st["key"] == "sigma3"]  # one confinement each: no envelope
    assert list(each["n_runs"]) == [1, 1] and each["friction_angle_deg"].isna().all()
    table = format_summary(result)
    assert "q_peak[MPa]" in table and f"{q['sigma3=4e+07'] / 1e6:.1f}" in table
    assert "events" not in table.splitlines()[-2]
    assert list(again.summary["action"]) == ["skipped", "skipped"]
    pd.testing.assert_frame_equal(again.statistics, result.statistics)


@pytest.mark.slow
@pytest.mark.parametrize("damage", ["rows lost", "another run's checkpoint"])
def test_a_run_its_kill_left_unresumable_is_simulated_again(tmp_path, caplog, damage):
    """A stopped run file that lost rows its checkpoint relies on, or one beside the
    checkpoint of the run it replaced (a kill between the new file's first flush and the
    old checkpoint's deletion), cannot be resumed (the resume refuses it, saying why): the
    sweep's worker simulates it again."""
    import h5py

    from labquake.solver import simulate
    from labquake.solver.drivers.fault import checkpoint_path
    from labquake.solver.scenes import scene_to_toml
    from labquake.sweep import run_task

    scene = resolve_scenes(load_campaign(_campaign(tmp_path, TINY)))["seed=0"]
    folder = tmp_path / "runs" / "seed=0"
    folder.mkdir(parents=True)
    stopped = simulate(scene, folder / "run.nc", progress=False, stop_at=3e-6)
    with h5py.File(stopped, "a") as f:
        held = f["time"].shape[0]
        if damage == "rows lost":
            f["slip"].resize(held // 2, axis=0)
            said = f"'slip' holds {held // 2} rows, its checkpoint"
    if damage != "rows lost":
        with h5py.File(checkpoint_path(stopped), "a") as f:
            f.attrs["run_id"] = "0" * 32
        said = "belongs to another run"
    import numba

    before = os.environ.get("NUMBA_NUM_THREADS")
    threads = numba.get_num_threads()
    with caplog.at_level("WARNING", logger="labquake.sweep"):
        result = run_task(str(folder), "seed=0", scene_to_toml(scene), threshold=0.05)
    assert result["status"] == "complete", result["error"]
    assert result["action"] == "restarted"
    # in a process where numba runs, the task's one thread is this thread's, for the task
    # only: NUMBA_NUM_THREADS set here made numba's next compilation raise ("Cannot set
    # NUMBA_NUM_THREADS to a different value once the threads have been launched")
    assert os.environ.get("NUMBA_NUM_THREADS") == before and numba.get_num_threads() == threads
    assert said in caplog.text
    with xr.open_dataset(stopped, engine="h5netcdf") as ds:
        assert ds.attrs["status"] == "complete"
        assert ds.sizes["time"] > held and ds["slip"].shape[0] == ds.sizes["time"]
        step = float(ds.time.diff("time").max())
        assert float(ds.time[-1]) == pytest.approx(scene.t_end, abs=step)


def test_a_sweep_without_a_report_leaves_no_earlier_one_behind(tmp_path, monkeypatch):
    """After ``--overwrite`` with another campaign whose runs all failed (or whose report
    failed, or was not asked for), ``DIR/report`` still held the earlier campaign's report
    beside a summary of other runs.  It is removed; with no complete run, or a report that
    failed, ``error.txt`` says why."""
    import pandas as pd

    from labquake.sweep import _clear_report, _report

    report = tmp_path / "report"
    (report / "r0").mkdir(parents=True)
    for name in ("report.csv", "report.md", "trends.png", "r0/friction.png"):
        (report / name).write_text("the earlier campaign's")
    (report / "notes.txt").write_text("the user's")  # not a report's: kept
    _report(tmp_path, pd.DataFrame({"run_id": ["seed=1"], "status": ["failed: boom"]}))
    assert sorted(p.name for p in report.iterdir()) == ["error.txt", "notes.txt"]
    assert "no run of the campaign is complete" in (report / "error.txt").read_text()
    _clear_report(tmp_path)  # (--overwrite of another campaign, before its runs)
    assert sorted(p.name for p in report.iterdir()) == ["notes.txt"]
    # a report that fails: the earlier one goes too, error.txt says why
    import labquake.report

    (report / "report.csv").write_text("the earlier campaign's")

    def fail(*args, **kwargs):
        raise RuntimeError("no figure today")

    monkeypatch.setattr(labquake.report, "report", fail)
    _report(tmp_path, pd.DataFrame({"run_id": ["seed=2"], "status": ["complete"]}))
    assert sorted(p.name for p in report.iterdir()) == ["error.txt", "notes.txt"]
    assert "no figure today" in (report / "error.txt").read_text()


def test_the_combined_catalogue_points_each_event_at_its_own_run_s_events(tmp_path):
    """``nearest_id`` (the event's nearest earlier neighbour, an ``event_id`` of its run)
    was copied unchanged into ``catalog.csv``, where it named another run's event: 140 of
    148 events on two synthetic catalogues."""
    from labquake.catalog import cluster_events
    from labquake.catalog.synthetic import gr_sequence
    from labquake.data_schema import write_catalog
    from labquake.sweep import _combine

    campaign = load_campaign('scene = "demo"\n[grid]\nseed = [0, 1]\n', text=True)
    per_run = {}
    for k, run in enumerate(campaign.runs):
        _, truth = gr_sequence(n_mainshocks=6, seed=k)
        events = cluster_events(truth)
        per_run[run.run_id] = events
        (tmp_path / "runs" / run.run_id).mkdir(parents=True)
        write_catalog(events, tmp_path / "runs" / run.run_id / "events.csv")
    summary = pd.DataFrame({"run_id": list(per_run), "status": ["complete"] * 2})
    cat, _ = _combine(campaign, tmp_path, summary)
    assert len(cat) == sum(len(e) for e in per_run.values()) > 20
    key = {(r, e): i for i, r, e in zip(cat.event_id, cat.run_id, cat.run_event_id,
                                        strict=True)}  # fmt: skip
    checked = 0
    for row in cat.itertuples():
        own = per_run[row.run_id].set_index("event_id").loc[row.run_event_id]
        for name in ("nearest_id", "parent_id"):
            want = int(own[name])
            got = int(getattr(row, name))
            assert got == (key[(row.run_id, want)] if want >= 0 else -1), (name, row)
            checked += want >= 0
    assert checked > 20


def test_files_a_sweep_would_replace_in_a_folder_without_its_campaign_are_refused(tmp_path):
    """A folder holding a summary.csv or catalog.csv but no campaign.toml had them
    replaced without --overwrite (and an earlier report deleted)."""
    from labquake.sweep import _check_campaign

    campaign = load_campaign(_campaign(tmp_path, TINY))
    out = tmp_path / "out"
    out.mkdir()
    assert _check_campaign(out, campaign, overwrite=False) is False  # empty: nothing to lose
    (out / "summary.csv").write_text("my notes\n")
    with pytest.raises(FileExistsError, match=r"holds \['summary.csv'\] but no campaign.toml"):
        sweep(campaign, out, n_workers=1, progress=False)
    assert sorted(p.name for p in out.iterdir()) == ["summary.csv"]
    assert (out / "summary.csv").read_text() == "my notes\n"
    assert _check_campaign(out, campaign, overwrite=True) is True


def test_a_key_some_runs_leave_out_keeps_its_integers_in_the_summary(tmp_path):
    """pandas filled the missing values with NaN and made the column float: a seed of
    123456789012345678 was written 1.2345678901234568e+17."""
    from labquake.sweep import _summary

    campaign = load_campaign('scene = "demo"\n[[runs]]\nseed = 123456789012345678\n'
                             '[[runs]]\nsigma3 = 9e7\n[[runs]]\nseed = 2\nsigma3 = 45e6\n',
                             text=True)  # fmt: skip
    _summary(campaign, tmp_path, {})
    back = pd.read_csv(tmp_path / "summary.csv", dtype={"seed": "Int64"})
    assert back["seed"].tolist()[::2] == [123456789012345678, 2] and back["seed"].isna()[1]
    assert "123456789012345678," in (tmp_path / "summary.csv").read_text()


def test_an_integer_for_a_float_key_names_the_run_as_that_float():
    """``sigma3 = [45000000]`` and ``[45e6]`` are one campaign to the folder check but
    named their runs ``sigma3=45000000`` and ``sigma3=4.5e+07``: a second sweep into the
    folder simulated every run again beside the first's."""
    a = load_campaign('scene = "demo"\n[grid]\nsigma3 = [45e6, 90e6]\nseed = [0, 1]\n',
                      text=True)  # fmt: skip
    b = load_campaign('scene = "demo"\n[grid]\nsigma3 = [45000000, 90000000]\n'
                      'seed = [0, 1]\n', text=True)  # fmt: skip
    assert [r.run_id for r in b.runs] == [r.run_id for r in a.runs]
    assert b.runs[0].run_id == "sigma3=4.5e+07_seed=0"  # (a seed stays an integer)
    assert b.runs[0].overrides == {"sigma3": 45e6, "seed": 0}


def test_a_catalogue_an_earlier_labquake_wrote_is_made_again(tmp_path):
    """A run's events.csv newer than its run file, by the same rule, is read back; one that
    lacks a column the catalogue step writes now (an earlier labquake's: no truncated_by)
    is made again, not mixed into the campaign's catalogue beside the new ones."""
    from labquake.data_schema import read_catalog, write_catalog
    from labquake.sweep import _catalogue

    from .test_report import _tiny_run

    run = _tiny_run(tmp_path / "run.nc")
    events_file = tmp_path / "events.csv"
    first, _ = _catalogue(run, events_file, 5.0, None)
    assert len(first) and "truncated_by" in first
    old = read_catalog(events_file).drop(columns=["truncated_by", "rupture_velocity_max"])
    write_catalog(old, events_file, overwrite=True)
    again, _ = _catalogue(run, events_file, 5.0, None)
    assert "truncated_by" in again and "truncated_by" in read_catalog(events_file)
    pd.testing.assert_frame_equal(again, first)
