"""``labquake report`` of triaxial runs: each value is what the run files hold, worked out
here by hand; the envelope is the line through the peaks; a mix of triaxial and fault
runs, a catalogue or a threshold for a triaxial run are refused; a run cut short gives
'not available' rows, not a traceback."""

import math

import h5py
import numpy as np
import pandas as pd
import pytest

from labquake import report as rp
from labquake.cli import main
from labquake.solver import load_scene, simulate

D = 720e-6
# the tiny sample of tests/test_solver_triaxial.py (72 grains, a few seconds a run), past
# its peak at 1.5 %
TINY = dict(width=6 * D, height=12 * D, isotropic_duration=20e-6, history_interval=1e-6,
            axial_strain_max=0.015, n_snapshots=4)  # fmt: skip


def _run(folder, sigma3, stop_at=None):
    scene = load_scene("triaxial-small", **{**TINY, "sigma3": sigma3})
    return simulate(scene, folder / f"T{sigma3 / 1e6:g}.nc", progress=False, stop_at=stop_at)


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    where = tmp_path_factory.mktemp("calibration")
    paths = [_run(where, 5e6), _run(where, 40e6)]
    rep = rp.report(paths, where / "out", keep_figures=True, dpi=50)
    return paths, rep


def _read(path):
    with h5py.File(path, "r") as f:
        h = {k: np.array(f["history"][k]) for k in f["history"] if f["history"][k].ndim == 1}
        g = {k: np.array(f["grains"][k]) for k in ("damage", "area", "snapshot_time")}
        attrs = dict(f.attrs)
    return h, g, attrs


def test_each_value_is_what_the_run_file_holds(calibration):
    paths, rep = calibration
    table = rep.table.set_index("key")
    for path, m in zip(paths, rep.measurements, strict=True):
        h, g, attrs = _read(path)
        col = table[m.label]
        ax = h["stage"] == 1
        e1, s1, s3 = h["axial_strain"][ax], h["sigma1"][ax], h["sigma3"][ax]
        q = s1 - s3
        i = int(np.argmax(q))
        assert float(col["peak_stress"]) == pytest.approx(1e-6 * q[i], rel=1e-12)
        assert float(col["peak_sigma1"]) == pytest.approx(1e-6 * s1[i], rel=1e-12)
        assert float(col["peak_strain"]) == pytest.approx(100 * e1[i], rel=1e-12)
        assert col["peak_reached"] == "yes" and q[i + 1:].min() < 0.95 * q[i]
        drop = (q[i] - q[i + 1:].min()) / q[i]
        assert float(col["post_peak_drop"]) == pytest.approx(100 * drop, rel=1e-12)
        # the initial modulus: least squares over 0.02-0.1 %, written out
        sel = (e1 >= 2e-4) & (e1 <= 1e-3)
        x, y = e1[sel], q[sel]
        slope = np.sum((x - x.mean()) * (y - y.mean())) / np.sum((x - x.mean()) ** 2)
        assert sel.sum() >= 5
        assert float(col["initial_modulus"]) == pytest.approx(1e-9 * slope, rel=1e-9)
        # the strain rate of the axial stage: the plate's velocity over the sample's height
        assert float(col["strain_rate"]) == pytest.approx(1.0 / TINY["height"], rel=0.02)
        ev = h["volumetric_strain"][ax]  # (zero at the axial stage's start)
        j = int(np.argmin(ev))
        assert float(col["compaction"]) == pytest.approx(100 * ev[j], rel=1e-12)
        assert ev[j] < 0 < ev[-1]  # compaction, then dilatancy (the paper's trend iii)
        assert float(col["dilatancy_onset"]) == pytest.approx(100 * e1[j], rel=1e-12)
        assert float(col["dilation"]) == pytest.approx(100 * (ev[-1] - ev[j]), rel=1e-12)
        t = h["time"][ax]
        assert float(col["broken_at_peak"]) == pytest.approx(
            100 * h["broken_fraction"][ax][i], rel=1e-12)  # fmt: skip
        assert t[i] == m.data["peak"].time
        assert float(col["broken_fraction"]) == pytest.approx(100 * h["broken_fraction"][-1],
                                                             rel=1e-12)  # fmt: skip
        d, a = g["damage"][-1], g["area"]
        assert float(col["mean_damage"]) == pytest.approx(np.sum(d * a) / np.sum(a), rel=1e-9)
        # the most damaged tenth of the area, grain by grain (the last one in part)
        order = np.argsort(-d, kind="stable")
        budget, carried = 0.1 * a.sum(), 0.0
        for k in order:
            take = min(a[k], budget)
            carried += d[k] * take
            budget -= take
            if budget <= 0:
                break
        assert float(col["damage_localization"]) == pytest.approx(
            100 * carried / np.sum(d * a), rel=1e-9)  # fmt: skip
        res = np.abs(h["energy_residual"]).max() / np.abs(h["external_work"]).max()
        assert float(col["energy_residual"]) == pytest.approx(100 * res, rel=1e-12)
        assert float(col["sigma3"]) == attrs["sigma3"] / 1e6
        assert col["confinement"] == "pressure" and col["czm_weighting"] == "per_side"
        assert float(col["n_grains"]) == attrs["n_grains"]
    # the paper's trends (i) and (iv) on these two runs, as report.md reads them
    q5, q40 = (float(table.loc["peak_stress", m.label]) for m in rep.measurements)
    d5, d40 = (float(table.loc["dilation", m.label]) for m in rep.measurements)
    md = rep.markdown.read_text(encoding="utf-8")
    assert q40 > q5 and "Strength rising with σ3 (the paper's trend i): yes" in md
    assert ("Dilation falling as σ3 rises (the paper's trend iv): "
            + ("yes" if d40 < d5 else "no") + f" ({d5:.3f}, {d40:.3f} % at σ3 = 5, 40 MPa)"
            ) in md  # fmt: skip
    e5 = float(table.loc["peak_strain", rep.measurements[0].label])
    assert (f"peak at ε1 = {e5:.3f} %; the paper: failure at ≈ 0.35 %, sudden, on two "
            "conjugate sharp fractures") in md  # fmt: skip
    assert table.loc["grain_size", "paper"] == "180" and table.loc["n_grains", "source"] == (
        "Table 1")  # fmt: skip


def test_the_envelope_is_the_line_through_the_two_peaks(calibration):
    _, rep = calibration
    (s3a, s1a), (s3b, s1b) = ((m.data["peak"].sigma3, m.data["peak"].sigma1)
                              for m in rep.measurements)  # fmt: skip
    k = (s1b - s1a) / (s3b - s3a)
    ucs = s1a - k * s3a
    phi = math.asin((k - 1) / (k + 1))
    fit = rep.envelope
    assert fit.n == 2 and fit.slope == pytest.approx(k, rel=1e-9)
    assert fit.ucs == pytest.approx(ucs, rel=1e-9)
    assert fit.friction_angle_deg == pytest.approx(math.degrees(phi), rel=1e-9)
    md = rep.markdown.read_text(encoding="utf-8")
    assert f"friction angle φ = {math.degrees(phi):.2f}°" in md
    assert f"σc = {ucs / 1e6:.1f} MPa" in md
    # the envelope figure: the peaks (left), the fitted line, a Mohr circle per peak (right)
    fig = rep.figure_objects["campaign"]["envelope"]
    left, right = fig.axes[:2]
    dots = left.lines[0].get_xydata()
    assert np.allclose(dots, [[s3a / 1e6, s1a / 1e6], [s3b / 1e6, s1b / 1e6]], rtol=1e-12)
    line = left.lines[1].get_xydata()
    assert np.allclose(line[:, 1], ucs / 1e6 + k * line[:, 0], rtol=1e-9)
    circle = right.lines[0].get_xydata()
    centre, radius = 0.5 * (s3a + s1a) / 1e6, 0.5 * (s1a - s3a) / 1e6
    assert np.allclose(np.hypot(circle[:, 0] - centre, circle[:, 1]), radius, rtol=1e-12)
    for name in ("calibration.png", "envelope.png", "report.csv", "report.md"):
        assert (rep.out_dir / name).read_bytes()[:4] in (b"\x89PNG", b"key,", b"# la")


def test_each_run_s_curves_are_its_history(calibration):
    paths, rep = calibration
    for path, m in zip(paths, rep.measurements, strict=True):
        h, _, _ = _read(path)
        ax = h["stage"] == 1
        fig = rep.figure_objects[m.label]["triaxial_curves"]
        q_panel, v_panel, b_panel = fig.axes[:3]
        curve = q_panel.lines[0].get_xydata()
        assert np.allclose(curve[:, 0], 100 * h["axial_strain"][ax], rtol=1e-12)
        assert np.allclose(curve[:, 1], 1e-6 * (h["sigma1"] - h["sigma3"])[ax], rtol=1e-12)
        assert np.allclose(v_panel.lines[0].get_ydata(), 100 * h["volumetric_strain"][ax])
        assert np.allclose(b_panel.lines[0].get_ydata(), 100 * h["broken_fraction"][ax])
        # the peak's dot, and the paper's failure strain at this sigma3 (dotted)
        p = m.data["peak"]
        assert q_panel.lines[1].get_xydata().tolist() == [[100 * p.axial_strain,
                                                            1e-6 * p.differential_stress]]
        paper = {5e6: 0.35, 40e6: 0.50}[p.sigma3]
        assert q_panel.lines[2].get_xdata()[0] == pytest.approx(paper)
        assert (rep.out_dir / m.label / "triaxial_damage_map.png").stat().st_size > 0


def test_a_triaxial_and_a_fault_run_or_a_catalogue_for_a_triaxial_run_are_refused(
        calibration, tmp_path, capsys):  # fmt: skip
    from .test_report import _tiny_run

    paths, _ = calibration
    fault = _tiny_run(tmp_path / "fault.nc")
    with pytest.raises(ValueError, match=r"T5.nc is a triaxial run and fault.nc a fault run"):
        rp.report([paths[0], fault], tmp_path / "mixed")
    assert main(["report", str(paths[0]), "--events", "e.csv", "-o", str(tmp_path / "o")]) == 2
    assert "does not exist" in capsys.readouterr().err  # (named first: it is not there)
    events = tmp_path / "e.csv"
    events.write_text("x\n")
    with pytest.raises(ValueError, match="given for a triaxial run: a triaxial run has no "
                                         "fault and no slip events"):  # fmt: skip
        rp.report(paths[0], tmp_path / "o", events=events)
    with pytest.raises(ValueError, match=r"threshold is 0\.1 for triaxial runs"):
        rp.report(paths[0], tmp_path / "o", threshold=0.1)
    assert not (tmp_path / "mixed").exists() and not (tmp_path / "o").exists()


def test_a_run_stopped_in_its_isotropic_stage_gives_not_available_rows(tmp_path, capsys):
    path = _run(tmp_path, 40e6, stop_at=5e-6)
    assert main(["report", str(path), "-o", str(tmp_path / "o")]) == 0
    out = capsys.readouterr().out
    assert "Traceback" not in out and "peak differential stress" in out
    table = pd.read_csv(tmp_path / "o" / "report.csv").set_index("key")
    for key in ("peak_stress", "initial_modulus", "compaction", "strain_rate"):
        assert "isotropic stage" in table.loc[key, "T40"], key
    md = (tmp_path / "o" / "report.md").read_text(encoding="utf-8")
    assert "* triaxial_curves: " in md and "no peak measured" in md
    # an earlier triaxial report is one labquake report knows as its own: replaced on ask
    assert main(["report", str(path), "-o", str(tmp_path / "o")]) == 2
    assert "holds an earlier report" in capsys.readouterr().err


def test_lower_bounds_and_runs_of_other_lengths_are_not_compared(calibration, tmp_path):
    """A run stopped before its peak (at ε1 ≈ 0.4 %, still compacting) beside a complete
    one: its largest σ1 − σ3 is a lower bound, left out of the strength trend and the
    envelope; its turn to dilatancy has not come; the dilations, over other lengths of
    run, are not compared."""
    paths, _ = calibration
    short = _run(tmp_path, 40e6, stop_at=55e-6)
    rep = rp.report([paths[0], short], tmp_path / "out", dpi=50)
    table = rep.table.set_index("key")
    assert table.loc["peak_reached", "T40"].startswith("no: still rising")
    assert table.loc["dilatancy_onset", "T40"] == (
        "not available: the sample compacts to the end of the run: no turn to dilatancy yet")
    assert float(table.loc["dilation", "T40"]) == 0.0
    md = rep.markdown.read_text(encoding="utf-8")
    assert ("Peaks not reached (lower bounds of the strength, left out of the trends and the "
            "envelope): T40.") in md
    assert "Strength rising with σ3" not in md  # (one peak reached)
    assert "Dilation against σ3 (the paper's trend iv): not compared, the runs end at" in md
    assert "Not available: 1 peaks reached, at 1 confinements" in md
    assert isinstance(rep.envelope, rp.NotAvailable)
