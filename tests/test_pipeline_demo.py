"""`labquake run` on the simulated demo, shortened: files, catalogue, figures, summary.

The full demo's numbers (145 us: 11 events, 3 over the whole fault, first friction peak 0.39
then 0.32-0.47, 19 % of the bonds broken) take about two minutes and are quoted in README;
the opt-in tests below check them, and this test runs the same pipeline on the first 40 us
(settling and the first third of the elastic loading) and checks what that stretch must
show.
"""

import numpy as np
import pytest

from labquake.data_schema import open_run, read_catalog, validate_catalog
from labquake.pipeline import format_demo_summary, run_demo
from labquake.stats import friction_summary


@pytest.fixture(scope="module")
def short_demo(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo")
    return out, run_demo(out, t_end=40e-6, progress=False)


@pytest.mark.slow
def test_shortened_demo_writes_the_run_the_catalogue_and_the_figures(short_demo):
    _, s = short_demo
    ds = open_run(s.run_file)
    assert ds.attrs["scene"] == "demo" and ds.attrs["status"] == "complete"
    # the shared rule: the larger of 5 V and the record's noise floor + 6 sigma
    from labquake.catalog import plan_detection

    plan = plan_detection(s.run_file)
    assert s.threshold == pytest.approx(plan.threshold, rel=1e-12)
    assert s.threshold >= 5 * ds.attrs["loading_velocity"] * (1 - 1e-12)
    assert s.threshold == pytest.approx(
        max(5 * ds.attrs["loading_velocity"], plan.noise.level(6.0)), rel=1e-12
    )
    ev = read_catalog(s.catalogue)
    validate_catalog(ev)
    assert len(ev) == s.n_events
    # every detection is above the threshold and inside the fault
    if len(ev):
        assert (ev["peak_slip_rate"] >= s.threshold).all()
        assert ev["x_min"].min() >= 0 and ev["x_max"].max() <= ds.attrs["fault_length"]
    from obspy import read_events

    assert len(read_events(str(s.quakeml))) == len(ev)
    names = {p.name for p in s.figures}
    assert {"friction.png", "slip_rate_spacetime.png", "damage_map.png",
            "damage_profile.png"} <= names  # fmt: skip
    assert all(p.stat().st_size > 10_000 for p in s.figures)
    text = format_demo_summary(s)
    assert "first peak" in text and f"{s.n_events} above" in text


@pytest.mark.slow
def test_shortened_demo_loads_the_fault_and_damages_it(short_demo):
    _, s = short_demo
    h = open_run(s.run_file, group="history")
    loading = h.stage.values >= 1
    mu = h.friction_fault.values[loading]
    # 22 us of loading: friction climbs (paper: first peak 0.3-0.4 at ~0.7 %)
    assert mu[-5:].mean() > mu[:5].mean() + 0.05
    assert 0.0 < s.final_strain < 0.01
    # damage grows with slip and never heals: the asperities crushed when the rough
    # surfaces closed, then more bonds break under load
    broken = h.broken_fraction.values
    assert np.all(np.diff(broken) >= 0) and 0.0 < broken[-1] < 0.5
    # the energy budget closes within 1 % of the work done on the sample
    assert abs(h.energy_residual.values[-1]) < 1e-2 * h.external_work.values[-1]
    assert s.simulated == pytest.approx(40e-6, abs=2e-6)  # within a history interval


def test_friction_summary_finds_the_first_peak_before_the_first_drop():
    import xarray as xr

    eps = np.linspace(0, 0.02, 201)
    mu = np.interp(eps, [0, 0.007, 0.008, 0.02], [0.0, 0.42, 0.30, 0.33])
    mu[150] = 0.45  # a later, higher spike is not the first peak
    stage = np.ones_like(eps)
    stage[:3] = 0
    mu[:3] = -0.5  # the isotropic stage's noise is ignored
    h = xr.Dataset({"friction_fault": ("time", mu), "axial_strain": ("time", eps),
                    "stage": ("time", stage)})  # fmt: skip
    peak, at, (lo, hi) = friction_summary(h)
    # (on a three-row running mean: the sharp top loses 0.006)
    assert peak == pytest.approx(0.42, abs=0.01) and at == pytest.approx(0.007, abs=2e-4)
    assert 0.30 <= lo < hi <= 0.42
    # the ringing of the sample during the first rise (the full demo's history had 0.158,
    # then 0.129) is not the first drop
    ring = mu.copy()
    ring[40:48] += 0.03 * np.array([1, -1, 1, -1, 1, -1, 1, -1])
    peak, at, _ = friction_summary(h.assign(friction_fault=("time", ring)))
    assert peak == pytest.approx(0.42, abs=0.01) and at == pytest.approx(0.007, abs=2e-4)
    assert friction_summary(h.assign(friction_fault=("time", ring)), smooth=1)[0] < 0.35


@pytest.mark.skipif(
    not __import__("os").environ.get("LABQUAKE_FULL_DEMO"),
    reason="the full demo takes about three minutes: LABQUAKE_FULL_DEMO=1 runs it",
)
def test_full_demo_catalogues_fault_wide_ruptures(tmp_path):
    """The numbers the README quotes, on the full 145 us demo."""
    s = run_demo(tmp_path, progress=False)
    ev = read_catalog(s.catalogue)
    assert s.n_events >= 5  # README: 11, 3 of them over the whole fault
    # ruptures, not noise bursts: every event spans >= 3 samples and >= 3 stations, and no
    # rupture speed above c_P is reported as a number
    ss = s.stick_slip
    assert ss["resolved_share"] == 1.0
    assert not (ev["rupture_velocity"] > float(ev.attrs["max_rupture_velocity"])).any()
    # at least one event over >= 90 % of the fault with a sigma1 drop >= 5 MPa
    assert max(e["sigma1_drop"] for e in ss["large_events"]) >= 5e6
    assert ev["magnitude"].max() - ev["magnitude"].min() > 1.0
    # friction of the paper's order: a first peak 0.3-0.4
    assert 0.3 < s.first_peak < 0.45
    h = open_run(s.run_file, group="history")
    assert np.all(np.diff(h.broken_fraction.values) >= 0) and s.broken_fraction > 0.1


@pytest.mark.skipif(
    not __import__("os").environ.get("LABQUAKE_FULL_DEMO"),
    reason="the full demo takes about three minutes: LABQUAKE_FULL_DEMO=1 runs it",
)
@pytest.mark.xfail(strict=True, reason="the demo creeps between events: locked 4.4 % (README)")
def test_full_demo_fault_is_locked_between_events(tmp_path):
    s = run_demo(tmp_path, progress=False)
    assert s.stick_slip["locked_fraction"] >= 0.8


# a demo of a few thousand steps (coarse grains on a flat cut), as in test_cli_newuser
_TINY = dict(grain_size=100e-6, fault_surface="flat", isotropic_duration=2e-6, t_end=6e-6)


def test_an_interrupted_run_goes_on_with_resume(tmp_path):
    """A `labquake run` stopped half-way (its run file stopped, its checkpoint beside it)
    is refused a plain rerun, naming --resume; `labquake run --resume` continues the run
    file to the bits of an uninterrupted one and catalogues it; once complete, a second
    --resume catalogues it again without simulating, replacing the catalogue."""
    from labquake import cli
    from labquake.pipeline import resume_demo
    from labquake.solver import load_scene, simulate

    scene = load_scene("demo", **_TINY)
    out = tmp_path / "run"
    out.mkdir()
    simulate(scene, out / "run.nc", progress=False, stop_at=3e-6)
    assert open_run(out / "run.nc").attrs["status"] == "stopped"
    with pytest.raises(FileExistsError, match=r"status 'stopped'.*labquake run -o .* --resume"):
        run_demo(out, progress=False, overrides=_TINY)
    s = resume_demo(out, progress=False, figures=False)
    assert "resume" in s.seconds and "simulate" not in s.seconds
    whole = simulate(scene, tmp_path / "whole.nc", progress=False)
    a, b = open_run(s.run_file), open_run(whole)
    assert a.attrs["status"] == "complete"
    for name in ("slip_rate", "shear_stress"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    validate_catalog(read_catalog(s.catalogue))
    (out / "events.csv").write_text("stale")
    again = resume_demo(out, progress=False, figures=False)
    assert again.seconds["resume"] < 5.0 and (out / "events.csv").read_text() != "stale"
    # the flags that would change the scene are refused with --resume
    args = cli.build_parser("run").parse_args(["run", "-o", str(out), "--resume", "--seed", "2"])
    with pytest.raises(ValueError, match="--seed does not apply"):
        cli._check_run(args)


def test_resume_refuses_a_folder_without_a_run_and_a_run_of_another_scene(tmp_path):
    from labquake.pipeline import resume_demo

    with pytest.raises(FileNotFoundError, match=r"holds no run file run\.nc"):
        resume_demo(tmp_path, progress=False)
    from importlib import resources

    import h5py

    text = resources.files("labquake.solver.scenes").joinpath("shear.toml").read_text()
    with h5py.File(tmp_path / "run.nc", "w") as f:  # a stopped shear run's attributes
        f.attrs.update(status="stopped", config=text)
    with pytest.raises(ValueError, match=r"scene 'shear', not the demo.*simulate --resume"):
        resume_demo(tmp_path, progress=False)
    with h5py.File(tmp_path / "run.nc", "w") as f:  # labquake run --synthetic's
        f.attrs.update(status="complete", source="labquake.catalog.synthetic",
                       config="n_mainshocks = 40")  # fmt: skip
    with pytest.raises(ValueError, match=r"synthetic sequence.*nothing to resume"):
        resume_demo(tmp_path, progress=False)


def test_the_summary_gives_a_rupture_velocity_with_its_interval_or_says_it_is_unresolved():
    import pandas as pd

    from labquake.pipeline import _velocity_text

    nan = np.nan
    rows = pd.DataFrame({
        "rupture_velocity": [3658.0, nan, nan, nan],
        "rupture_velocity_min": [3460.0, 3950.0, nan, nan],
        "rupture_velocity_max": [3879.0, nan, nan, nan],
        "rupture_velocity_unresolved": [False, True, True, False],
    })  # fmt: skip
    assert [_velocity_text(r) for r in rows.itertuples()] == [
        "3658 (3460-3879)", "unresolved, > 3950", "unresolved", "-"]
    old = rows[["rupture_velocity"]].head(1)  # a catalogue written before the bounds
    assert [_velocity_text(r) for r in old.itertuples()] == ["3658"]
