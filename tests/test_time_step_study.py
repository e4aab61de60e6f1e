"""The pure parts of benchmarks/bench_time_step.py (no simulation): matching a coarse
catalogue to the full-rate one, the largest-event and stress-drop statistics, and the
tolerance verdicts of the time-step table."""

import importlib.util
import math
from pathlib import Path

import pandas as pd
import pytest

_PATH = Path(__file__).resolve().parents[1] / "benchmarks" / "bench_time_step.py"
_spec = importlib.util.spec_from_file_location("bench_time_step", _PATH)
bts = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(bts)


def _events(rows):
    cols = ("t_start", "t_end", "x_min", "x_max", "moment")
    return pd.DataFrame([dict(zip(cols, r, strict=True)) for r in rows])


def test_match_shares_by_number_and_moment():
    us, mm = 1e-6, 1e-3
    full = _events([
        (10 * us, 11 * us, 0.0, 1 * mm, 1.0),  # overlapped by the first coarse event
        (20 * us, 20.1 * us, 2 * mm, 2.1 * mm, 3.0),  # coarse one ends 0.2 us before: found
        (30 * us, 30.1 * us, 0.0, 0.1 * mm, 6.0),  # same time as a coarse event, not place
    ])  # fmt: skip
    coarse = _events([
        (10.5 * us, 12 * us, 0.5 * mm, 2 * mm, 1.0),
        (19.5 * us, 19.8 * us, 2.05 * mm, 2.2 * mm, 3.0),
        (30 * us, 30.1 * us, 1 * mm, 2 * mm, 6.0),
    ])  # fmt: skip
    share, moment = bts.match_shares(full, coarse, dt_coarse=0.25 * us)
    assert share == pytest.approx(2 / 3)
    assert moment == pytest.approx(4 / 10)
    # a coarser sample widens the time tolerance but never the spatial one
    assert bts.match_shares(full, coarse, dt_coarse=0.1 * us) == pytest.approx((1 / 3, 0.1))
    assert bts.match_shares(full, coarse.iloc[:0], 1e-6) == (0.0, 0.0)
    assert all(math.isnan(v) for v in bts.match_shares(full.iloc[:0], coarse, 1e-6))


def test_catalogue_statistics_largest_by_moment_in_si_display_units():
    ev = pd.DataFrame({
        "moment": [1e3, 5e3, 2e3], "magnitude": [-5.0, -4.5, -4.8],
        "slip_max": [1e-6, 2.5e-6, 4e-6],  # the largest slip is not the largest event's
        "extent": [1e-3, 3e-3, 0.5e-3], "stress_drop": [2e6, float("nan"), -1e6],
    })  # fmt: skip
    s = bts.catalogue_statistics(ev)
    assert s["n_events"] == 3
    assert (s["mw_max"], s["slip_max_um"], s["extent_max_mm"]) == pytest.approx((-4.5, 2.5, 3))
    assert s["drop_median_mpa"] == pytest.approx(0.5)  # NaN drops left out
    assert s["drop_mean_mpa"] == pytest.approx(0.5)
    assert s["drop_positive"] == pytest.approx(0.5)
    empty = bts.catalogue_statistics(ev.iloc[:0])
    assert empty["n_events"] == 0 and math.isnan(empty["mw_max"])


def test_tolerance_verdicts_relative_before_chaos_spread_after():
    ref = {"first_peak": 0.40, "first_peak_strain": 0.0075, "n_events": 20, "mw_max": -4.6}
    spreads = {"n_events": 4.0, "mw_max": 0.1}
    near = {"first_peak": 0.406, "first_peak_strain": 0.0074, "n_events": 23, "mw_max": -4.75}
    v = bts.tolerance_verdicts(near, ref, spreads)
    assert v["first_peak"] is True and v["first_peak_strain"] is True  # 1.5 % and 1.3 % off
    far = {"first_peak": 0.41, "first_peak_strain": 0.0075, "n_events": 25, "mw_max": -4.65}
    w = bts.tolerance_verdicts(far, ref, spreads)
    assert w["first_peak"] is False  # 2.5 % off
    assert w["n_events"] is False and w["mw_max"] is True  # 5 > 4; 0.05 <= 0.1
    assert v["n_events"] is True and v["mw_max"] is False  # 3 <= 4; 0.15 > 0.1
    assert v["stick_lo"] is None  # no value, no spread: not judged


def test_first_slip_finds_the_drop_not_the_early_ringing():
    import numpy as np

    rng = np.random.default_rng(0)
    n, onset = 600, 450
    mu = np.minimum(np.linspace(0.0, 0.6, n), 0.4)  # elastic rise to a plateau at 0.4
    mu[onset + 1 :] = 0.34  # the first macroscopic slip: a 15 % drop
    mu += rng.normal(0, 0.01, n)  # ringing
    mu[100:103] -= 0.05  # a dip early on (friction ~0.1): more than 10 % of it
    eps = np.linspace(0.0, 0.012, n)
    peak, strain, i = bts.first_slip(mu, eps)
    assert abs(i - onset) <= 3  # a 5-sample running mean blurs the step by 2 samples
    assert strain == pytest.approx(eps[onset], abs=3 * eps[1])
    assert peak == pytest.approx(0.4, abs=0.015)
    # no drop: the record's (smoothed) maximum
    peak, strain, i = bts.first_slip(np.linspace(0, 0.3, 50), np.linspace(0, 1e-3, 50))
    assert i >= 47 and peak == pytest.approx(0.3, abs=0.01)


def test_step_groups_and_the_run_to_run_spread_of_the_repeated_steps():
    def rec(name, factor, n, peak):
        return {"name": name, "factor": factor, "n_events": n, "first_peak": peak}

    records = {r["name"]: r for r in [
        rec("step-0.8", 0.8, 20, 0.41), rec("step-0.4", 0.4, 26, 0.43),
        rec("step-0.8+", 0.8, 17, 0.42), rec("step-0.8-", 0.8, 22, 0.40),
        rec("step-0.6", 0.6, 40, 0.30), rec("seed-2", 0.8, 1, 0.1),
    ]}  # fmt: skip
    groups = bts.step_groups(records)
    assert list(groups) == ["step-0.4", "step-0.6", "step-0.8"]  # by step, seeds apart
    assert [r["name"] for r in groups["step-0.8"]] == ["step-0.8", "step-0.8+", "step-0.8-"]
    sp = bts.run_to_run_spreads(groups)
    # only the step with three realisations counts: single runs carry no spread
    assert sp["n_events"] == 5 and sp["first_peak"] == pytest.approx(0.02)
    assert math.isnan(sp["stick_lo"])


def test_split_damping_rows_are_judged_on_the_explicit_steps_spreads():
    base = {"dt": 1e-9, "factor": 0.4, "s_per_us": 1.0, "sigma1_early": 42.5e6,
            "broken_early": 0.088, "first_peak": 0.43, "first_peak_strain": 0.0077,
            "stick_lo": 0.30, "stick_hi": 0.41, "n_events": 30, "mw_max": -4.5,
            "slip_max_um": 4.0, "extent_max_mm": 3.0, "drop_median_mpa": 2.0,
            "drop_mean_mpa": 3.0, "broken_fraction": 0.30, "energy_residual": 2e-3,
            "status": "complete"}  # fmt: skip

    def rec(name, **kw):
        return base | {"name": name} | kw

    records = {r["name"]: r for r in [
        rec("step-0.4", n_events=30), rec("step-0.4+", n_events=28),
        rec("step-0.4-", n_events=31),
        # split: a wide spread of its own (16 to 40) must not widen the tolerance
        rec("split-0.8", factor=0.8, n_events=16), rec("split-0.8+", factor=0.8, n_events=19),
        rec("split-0.8-", factor=0.8, n_events=40),
        rec("split-0.4", factor=0.4, n_events=29),
    ]}  # fmt: skip
    assert list(bts.step_groups(records)) == ["step-0.4"]
    assert list(bts.step_groups(records, "split-")) == ["split-0.4", "split-0.8"]
    table = bts.step_table(records).split("\n")
    median = next(line for line in table if "split-0.8: median of 3" in line)
    assert median.rstrip(" |").endswith("no: n_events")  # 19 against 30, range 3
    single = next(line for line in table if line.startswith("| split-0.4 |"))
    assert single.rstrip(" |").endswith("yes")  # 29 against 30
