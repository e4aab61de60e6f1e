"""``labquake report`` of triaxial runs: the calibration of the paper's Section II measured
the way it reads its own (Figures 2-4), beside what its text says.

The paper calibrates its discrete model of Carrara marble on Fredrich et al. (1989)'s
triaxial tests: σ1 − σ3 and the volumetric strain against the axial strain at σ3 = 5, 40,
120 and 190 MPa (Figure 2), and where and how each sample fails (Figures 3-4).  Its text
gives the failure strains and the qualitative features; its stresses (and Fredrich et
al.'s) are only in Figure 2, so the strengths are measured here and compared with nothing
but each other.  :func:`measure` reads one run file (each value from
:mod:`labquake.stats`: :func:`~labquake.stats.peak_strength`,
:func:`~labquake.stats.initial_modulus`, :func:`~labquake.stats.dilatancy`,
:func:`~labquake.stats.damage_localization`); :func:`labquake.report.report` writes the
table, the figures and, for several runs, the curves side by side and the Mohr–Coulomb
envelope of their peaks (:func:`~labquake.stats.mohr_coulomb_fit`).  ``docs/report.md``
says what each row is.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np

from labquake._report_table import (
    Measurement,
    NotAvailable,
    NotAvailableError,
    PaperValue,
    _config,
    _figure_lines,
    _loading,
    _need,
    _open_group,
    _try,
    format_value,
)

_NO = None  # the paper gives no number

CALIBRATION_VALUES: tuple[PaperValue, ...] = (
    # -- the run's scale (paper: Section II, Table 1) --
    PaperValue("scene", "scale", "scene", "",
               "the calibration on Fredrich et al. (1989), in 2-D plane strain", _NO, _NO,
               "Sect. II"),
    PaperValue("sample_size", "scale", "sample width × height", "mm",
               "15.88 × 38.10 (the tests' sample, at scale)", _NO, _NO, "Sect. II, Fig. 1A"),
    PaperValue("grain_size", "scale", "grain size d", "µm", "180", 180.0, 180.0, "Table 1"),
    PaperValue("n_grains", "scale", "grains", "1", "≈ 17 000", 17e3, 17e3, "Table 1"),
    PaperValue("sigma3", "scale", "confining stress σ3", "MPa", "5, 40, 120, 190", 5.0, 190.0,
               "Table 1"),
    PaperValue("confinement", "scale", "confinement", "",
               "elastic membranes (E = 1 MPa), Coulomb friction 0.3 on the grains", _NO, _NO,
               "Sect. II, Fig. 1B"),
    PaperValue("czm_weighting", "scale", "contact law weighting across an interface", "",
               "not said (docs/solver.md, “Calibration”)", _NO, _NO, "—"),
    PaperValue("loading_velocity", "scale", "upper plate velocity", "m/s", "1", 1.0, 1.0,
               "Table 1"),
    PaperValue("strain_rate", "scale", "axial strain rate, axial stage", "1/s", "26.2", 26.2,
               26.2, "Table 1"),
    PaperValue("time_step", "scale", "time step", "ns", "5", 5.0, 5.0, "Table 1"),
    PaperValue("simulated_time", "scale", "simulated time", "µs", "not given", _NO, _NO, "—"),
    PaperValue("final_axial_strain", "scale", "final axial strain ε1", "%",
               "past failure (the tests: a few %)", _NO, _NO, "Sect. II, Fig. 2"),
    # -- elasticity --
    PaperValue("initial_modulus", "elasticity",
               "initial modulus: slope of σ1 − σ3 over ε1 = 0.02–0.1 %", "GPa",
               "“well represented”, no number (the continuum of Sect. III: E = 70 GPa, "
               "ν = 0.29, E/(1 − ν²) = 76.4 in plane strain)", _NO, _NO,
               "Sect. II, Fig. 2; Sect. III"),
    # -- strength --
    PaperValue("peak_stress", "strength", "peak differential stress σ1 − σ3", "MPa",
               "rises with σ3; numbers only in Fig. 2", _NO, _NO, "Sect. II, Fig. 2"),
    PaperValue("peak_sigma1", "strength", "σ1 at the peak", "MPa", "numbers only in Fig. 2",
               _NO, _NO, "Fig. 2"),
    PaperValue("peak_strain", "strength", "axial strain at the peak", "%",
               "failure at ≈ 0.35 (5 MPa), ≈ 0.50 (40 MPa), beyond ≈ 0.90 (120, 190 MPa)",
               0.35, 0.90, "Sect. II, Fig. 3"),
    PaperValue("peak_reached", "strength", "a peak: σ1 − σ3 falls by 5 % after it", "",
               "a peak at low σ3, work hardening at high σ3", _NO, _NO, "Sect. II, Fig. 2"),
    PaperValue("post_peak_drop", "strength",
               "fall of σ1 − σ3 after the peak to its lowest, share of the peak", "%",
               "a sharp drop at low σ3 (the marble's slow softening missed)", _NO, _NO,
               "Sect. II, Fig. 2"),
    # -- volume --
    PaperValue("compaction", "volume", "largest compaction: smallest ε_V", "%",
               "ε_V < 0 while the sample is elastic", _NO, _NO, "Sect. II, Fig. 2"),
    PaperValue("dilatancy_onset", "volume", "axial strain of the turn to dilatancy", "%",
               "beyond the elastic domain", _NO, _NO, "Sect. II, Fig. 2"),
    PaperValue("dilation", "volume", "dilation after the turn: last ε_V − smallest", "%",
               "falls strongly as σ3 rises", _NO, _NO, "Sect. II, Fig. 2"),
    PaperValue("final_volumetric_strain", "volume", "volumetric strain at the end", "%",
               "numbers only in Fig. 2", _NO, _NO, "Fig. 2"),
    # -- damage (Figures 3-4) --
    PaperValue("broken_at_peak", "damage", "bonds broken at the peak", "%", "not given", _NO,
               _NO, "—"),
    PaperValue("broken_fraction", "damage", "bonds broken at the end", "%", "not given", _NO,
               _NO, "—"),
    PaperValue("mean_damage", "damage", "mean relative damage, last snapshot (area-weighted)",
               "1", "not given", _NO, _NO, "Fig. 3"),
    PaperValue("damage_localization", "damage",
               "share of the damage in the most damaged 10 % of the area, last snapshot",
               "%", "localized at 5 MPa (two conjugate fractures, the rest intact), shear "
               "bands at 40 MPa, spread over the whole sample at 120–190 MPa", _NO, _NO,
               "Sect. II, Figs. 3–4"),
    # -- energy --
    PaperValue("energy_residual", "energy",
               "largest |energy balance residual| / largest |external work|", "%",
               "not given", _NO, _NO, "—"),
)  # fmt: skip
"""The rows of a triaxial run's report with the paper's values (``low``/``high`` in the
row's unit, ``None`` where it gives no number)."""

CALIBRATION = {row.key: row for row in CALIBRATION_VALUES}

# the paper's failure strains (Section II, on its Figure 3), by σ3 [Pa]: (ε1 [1], text,
# whether it is a lower bound)
PAPER_FAILURE = {
    5e6: (0.0035, "≈ 0.35 %, sudden, on two conjugate sharp fractures", False),
    40e6: (0.0050, "≈ 0.50 %, less sudden, on two conjugate shear bands", False),
    120e6: (0.0090, "beyond ≈ 0.90 %, progressive, spread over the sample", True),
    190e6: (0.0090, "beyond ≈ 0.90 %, progressive, spread over the sample", True),
}

TRIAXIAL_FIGURES = (
    ("triaxial_curves", "σ1 − σ3, volumetric strain and bonds broken against axial strain "
                        "(paper Fig. 2), the peak marked, the paper's failure strain dotted"),
    ("triaxial_damage_map", "Grain damage at the axial stage's start, near the peak and at the "
                            "end (paper Fig. 3)"),
)  # fmt: skip
"""The figures of each triaxial run (name, caption)."""

COMBINED_FIGURES = (
    ("calibration", "The runs' curves side by side (paper Fig. 2)"),
    ("envelope", "The peaks' σ1 against σ3 with their Mohr–Coulomb line, and their Mohr "
                 "circles under the envelope"),
)  # fmt: skip
"""The figures of a report of several triaxial runs (name, caption)."""

LOCALIZATION_SHARE = 0.1  # of the area: the most damaged grains of damage_localization


def is_triaxial(path) -> bool:
    """Whether the run file at ``path`` holds a triaxial run (its scene's ``kind``, from the
    ``config`` attribute; a file without one: a history with ``volumetric_strain`` and no
    fault record)."""
    import h5py

    with h5py.File(path, "r") as f:
        kind = _config(dict(f.attrs)).get("kind")
        if kind is not None:
            return kind == "triaxial"
        return "time" not in f and "history" in f and "volumetric_strain" in f["history"]


def paper_failure(sigma3):
    """The paper's failure strain at ``sigma3`` [Pa] (one of its four confinements, within
    1 %): ``(strain, text, lower_bound)``, or None."""
    for s3, value in PAPER_FAILURE.items():
        if sigma3 is not None and math.isfinite(sigma3) and abs(sigma3 - s3) <= 0.01 * s3:
            return value
    return None


def measure(path, *, label=None) -> Measurement:
    """Measure one triaxial run file as the paper's Section II reads its runs.

    Rows the file cannot give are :class:`~labquake.report.NotAvailable` with the reason.
    ``data`` holds the open groups, the :class:`~labquake.stats.PeakStrength` (``peak``)
    and the :class:`~labquake.stats.Dilatancy` (``dilatancy``) for the figures; close it
    with :func:`labquake.report.close`.
    """
    from labquake.stats import damage_localization, dilatancy, initial_modulus, peak_strength

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"run file {str(path)!r} does not exist")
    data: dict = {}
    run = _open_group(path, None, data)
    if isinstance(run, NotAvailable):
        raise ValueError(f"{path.name}: not a run file: {run.reason}")
    history = _open_group(path, "history", data)
    grains = _open_group(path, "grains", data)
    data.update(run=run, history=history, grains=grains)
    attrs = dict(run.attrs)
    config = _config(attrs)
    values: dict = {"scene": str(attrs.get("scene", config.get("name", "?")))}

    def size():
        if "width" not in config or "height" not in config:
            raise NotAvailableError("no width/height in the run's config")
        return f"{1e3 * config['width']:g} × {1e3 * config['height']:g}"

    def number(key, attr=None):
        def get():
            for source in (attrs.get(attr or key), config.get(key)):
                if source is not None:
                    return float(source)
            raise NotAvailableError(f"no {attr or key} in the run's attributes or config")

        return get

    def text(key):
        def get():
            value = attrs.get(key, config.get(key))
            if value is None:
                raise NotAvailableError(f"no {key} in the run's attributes or config")
            return str(value)

        return get

    _try(values, "sample_size", size)
    _try(values, "grain_size", number("grain_size"))
    _try(values, "n_grains", number("n_grains"))
    _try(values, "sigma3", number("sigma3"))
    _try(values, "confinement", text("confinement"))
    _try(values, "czm_weighting", text("czm_weighting"))
    _try(values, "loading_velocity", number("plate_velocity", "loading_velocity"))
    _try(values, "time_step", number("time_step"))

    def h():
        return _need(history, "no history group")

    def axial_rows(*names):
        hist = h()
        for name in names:
            if name not in hist:
                raise NotAvailableError(f"history lacks {name!r}")
        rows = np.flatnonzero(np.asarray(hist["stage"].values) == 1) if "stage" in hist else (
            np.arange(hist.sizes["time"]))  # fmt: skip
        if rows.size == 0:
            raise NotAvailableError("the run ends in its isotropic stage")
        return [np.asarray(hist[name].values, float)[rows] for name in names]

    def strain_rate():
        t, e1 = axial_rows("time", "axial_strain")
        if t.size < 2:
            raise NotAvailableError("fewer than 2 rows of the axial stage")
        return float(np.polyfit(t, e1, 1)[0])

    _try(values, "strain_rate", strain_rate)
    _try(values, "simulated_time", lambda: float(np.asarray(h()["time"].values, float)[-1]))
    _try(values, "final_axial_strain", lambda: float(axial_rows("axial_strain")[0][-1]))
    _try(values, "initial_modulus", lambda: initial_modulus(h()))

    def peak():
        p = peak_strength(_loading(h()))  # (a history without stages: all axial)
        data["peak"] = p
        reached = "yes" if p.reached else "no: still rising (a lower bound of the strength)"
        return p.differential_stress, p.sigma1, p.axial_strain, reached

    _try(values, ("peak_stress", "peak_sigma1", "peak_strain", "peak_reached"), peak)

    def drop():
        p = data.get("peak")
        if p is None:
            raise NotAvailableError("no peak")
        if not p.reached:
            raise NotAvailableError("no peak reached")
        t, s1, s3 = axial_rows("time", "sigma1", "sigma3")
        after = (s1 - s3)[t > p.time]
        return float((p.differential_stress - np.nanmin(after)) / p.differential_stress)

    _try(values, "post_peak_drop", drop)

    def volume():
        d = dilatancy(h())
        data["dilatancy"] = d
        onset = d.onset_strain if math.isfinite(d.onset_strain) else NotAvailable(
            "the sample compacts to the end of the run: no turn to dilatancy yet")  # fmt: skip
        return d.compaction, onset, d.dilation, d.final

    _try(values, ("compaction", "dilatancy_onset", "dilation", "final_volumetric_strain"),
         volume)  # fmt: skip

    def broken():
        t, b = axial_rows("time", "broken_fraction")
        p = data.get("peak")
        at_peak = float(b[np.argmin(np.abs(t - p.time))]) if p is not None else NotAvailable(
            "no peak")  # fmt: skip
        return at_peak, float(np.asarray(h()["broken_fraction"].values, float)[-1])

    _try(values, ("broken_at_peak", "broken_fraction"), broken)

    def damage():
        g = _need(grains, "no grains group")
        for name in ("damage", "area"):
            if name not in g:
                raise NotAvailableError(f"the grains group lacks {name!r}")
        if g.sizes.get("snapshot", 0) == 0:
            raise NotAvailableError("no grain snapshot")
        d = np.asarray(g["damage"].isel(snapshot=-1).values, float)
        a = np.asarray(g["area"].values, float)
        mean = float(np.sum(d * a) / np.sum(a))
        share = damage_localization(d, a, LOCALIZATION_SHARE)
        return mean, (share if math.isfinite(share) else NotAvailable("no damage"))

    _try(values, ("mean_damage", "damage_localization"), damage)

    def residual():
        res, ext = (np.asarray(h()[k].values, float) for k in ("energy_residual",
                                                              "external_work"))  # fmt: skip
        top = np.nanmax(np.abs(ext))
        if not top > 0:
            raise NotAvailableError("no external work")
        return float(np.nanmax(np.abs(res)) / top)

    _try(values, "energy_residual", residual)
    return Measurement(path, label or path.stem, values, None, "", data, CALIBRATION)


# -- figures -------------------------------------------------------------------------------


def figure_builders(m) -> dict:
    """name -> a function drawing that figure of one triaxial run (raising
    ``NotAvailableError`` where the files lack what it needs)."""
    from labquake.stats import plots

    d = m.data

    def curves():
        h = _need(d["history"], "no history group")
        if not _has_axial_stage(h):
            raise NotAvailableError("the run ends in its isotropic stage")
        strain = paper_failure(_number(m.values.get("sigma3")))
        return plots.plot_triaxial_curves([h], [m.label], peaks=[d.get("peak")],
                                          paper_strains=[strain[0] if strain else None])

    def damage_map():
        g = _need(d["grains"], "no grains group")
        n = g.sizes.get("snapshot", 0)
        if n == 0:
            raise NotAvailableError("no grain snapshot")
        shown = [0, n - 1]
        p = d.get("peak")
        if p is not None:
            times = np.asarray(g["snapshot_time"].values, float)
            shown.insert(1, int(np.argmin(np.abs(times - p.time))))
        return plots.plot_damage_map(g, sorted(set(shown)))

    return {"triaxial_curves": curves, "triaxial_damage_map": damage_map}


def _has_axial_stage(history) -> bool:
    if isinstance(history, NotAvailable):
        return False
    return "stage" not in history or bool((np.asarray(history["stage"].values) == 1).any())


def _number(value):
    return float(value) if isinstance(value, float) else math.nan


def envelope(measurements):
    """The Mohr–Coulomb envelope of the runs' peaks that were reached
    (:func:`~labquake.stats.mohr_coulomb_fit`), or :class:`~labquake.report.NotAvailable`
    saying why there is none."""
    from labquake.stats import mohr_coulomb_fit

    peaks = [m.data.get("peak") for m in measurements]
    reached = [p for p in peaks if p is not None and p.reached]
    if len({p.sigma3 for p in reached}) < 2:
        return NotAvailable(f"{len(reached)} peaks reached, at "
                            f"{len({p.sigma3 for p in reached})} confinements: an envelope "
                            "needs peaks at two at least")  # fmt: skip
    try:
        return mohr_coulomb_fit([p.sigma3 for p in reached], [p.sigma1 for p in reached])
    except ValueError as exc:
        return NotAvailable(str(exc))


def combined_builders(measurements, fit) -> dict:
    """name -> a function drawing that figure of several triaxial runs."""
    from labquake.stats import plots

    def calibration():
        runs = [m for m in measurements if _has_axial_stage(m.data["history"])]
        if not runs:
            raise NotAvailableError("no run has an axial stage")
        order = sorted(runs, key=lambda m: _number(m.values.get("sigma3")))
        strains = [paper_failure(_number(m.values.get("sigma3"))) for m in order]
        return plots.plot_triaxial_curves(
            [m.data["history"] for m in order], [m.label for m in order],
            peaks=[m.data.get("peak") for m in order],
            paper_strains=[s[0] if s else None for s in strains],
        )  # fmt: skip

    def strength_envelope():
        peaks = [m.data.get("peak") for m in measurements if m.data.get("peak") is not None]
        if not peaks:
            raise NotAvailableError("no run has a peak")
        return plots.plot_strength_envelope(
            [p.sigma3 for p in peaks], [p.sigma1 for p in peaks], [p.reached for p in peaks],
            None if isinstance(fit, NotAvailable) else fit,
        )  # fmt: skip

    return {"calibration": calibration, "envelope": strength_envelope}


# -- the text ------------------------------------------------------------------------------


def _scale_line(m) -> str:
    def num(key, fmt):
        x = m.display(key)
        return fmt.format(format_value(x, key)) if isinstance(x, float) else None

    size = m.values.get("sample_size")
    parts = [
        m.values["scene"],
        f"{size} mm sample" if isinstance(size, str) else None,
        num("grain_size", "{} µm grains"),
        num("n_grains", "{} grains"),
        num("sigma3", "σ3 = {} MPa"),
        m.values.get("confinement") if isinstance(m.values.get("confinement"), str) else None,
        num("final_axial_strain", "ε1 to {} %"),
    ]
    return ", ".join(p for p in parts if p)


def _against_paper(measurements) -> list:
    """Bullets: each run's peak strain beside the paper's failure strain at its σ3, and the
    paper's trends across the runs (strength rising with σ3, dilation falling)."""
    lines = []
    for m in measurements:
        s3 = _number(m.values.get("sigma3"))
        ref = paper_failure(s3)
        p = m.data.get("peak")
        if ref is None:
            at = f"σ3 = {1e-6 * s3:g} MPa" if math.isfinite(s3) else "σ3 not available"
            lines.append(f"* **{m.label}** ({at}): the paper's text gives failure strains "
                         "at σ3 = 5, 40, 120 and 190 MPa only.")  # fmt: skip
            continue
        if p is None:
            lines.append(f"* **{m.label}**: no peak measured ({m.values['peak_stress']}); "
                         f"the paper: failure at {ref[1]}.")  # fmt: skip
            continue
        state = "peak" if p.reached else "largest σ1 − σ3 (no peak reached)"
        lines.append(f"* **{m.label}** (σ3 = {1e-6 * s3:g} MPa): {state} at "
                     f"ε1 = {100 * p.axial_strain:.3f} %; the paper: failure at {ref[1]} "
                     "(Sect. II).")  # fmt: skip
    q = _by_sigma3((p.sigma3, p.differential_stress) for m in measurements
                   if (p := m.data.get("peak")) is not None and p.reached)  # fmt: skip
    bounds = [m.label for m in measurements
              if (p := m.data.get("peak")) is not None and not p.reached]  # fmt: skip
    if bounds:
        lines.append("* Peaks not reached (lower bounds of the strength, left out of the "
                     "trends and the envelope): " + ", ".join(bounds) + ".")  # fmt: skip
    if len(q) >= 2:
        rising = all(b > a for a, b in itertools.pairwise(q.values()))
        lines.append("* Strength rising with σ3 (the paper's trend i): "
                     f"{'yes' if rising else 'no'} (peak σ1 − σ3 "
                     + ", ".join(f"{1e-6 * v:.1f}" for v in q.values())
                     + " MPa at σ3 = " + ", ".join(f"{1e-6 * s:g}" for s in q)
                     + " MPa).")  # fmt: skip
    dil = _by_sigma3((_number(m.values.get("sigma3")), m.values.get("dilation"))
                     for m in measurements if isinstance(m.values.get("dilation"), float))
    ends = [v for m in measurements
            if isinstance(v := m.values.get("final_axial_strain"), float)]  # fmt: skip
    if len(dil) >= 2 and ends and max(ends) > 1.01 * min(ends):
        # (the dilation grows with how far a run goes: runs ending elsewhere do not compare)
        lines.append("* Dilation against σ3 (the paper's trend iv): not compared, the runs "
                     f"end at ε1 = {100 * min(ends):.3g} to {100 * max(ends):.3g} %.")
        dil = {}
    if len(dil) >= 2:
        falling = all(b < a for a, b in itertools.pairwise(dil.values()))
        lines.append("* Dilation falling as σ3 rises (the paper's trend iv): "
                     f"{'yes' if falling else 'no'} ("
                     + ", ".join(f"{100 * d:.3f}" for d in dil.values())
                     + " % at σ3 = " + ", ".join(f"{1e-6 * s:g}" for s in dil)
                     + " MPa).")  # fmt: skip
    return lines


def _by_sigma3(pairs) -> dict:
    """σ3 -> the mean of the values at it, in σ3 order (runs at one σ3, several seeds, are
    averaged before the trend is read)."""
    groups: dict = {}
    for s3, v in pairs:
        if math.isfinite(s3):
            groups.setdefault(s3, []).append(v)
    return {s3: float(np.mean(groups[s3])) for s3 in sorted(groups)}


def _envelope_lines(fit, measurements) -> list:
    left = [m.label for m in measurements
            if m.data.get("peak") is not None and not m.data["peak"].reached]  # fmt: skip
    if isinstance(fit, NotAvailable):
        return [f"Not available: {fit.reason}."]
    lines = [
        f"Fitted to the {fit.n} peaks reached (labquake.stats.mohr_coulomb_fit: σ1 = σc + k σ3 "
        "by least squares):",
        "",
        f"* friction angle φ = {fit.friction_angle_deg:.2f}° (tan φ = "
        f"{fit.friction_coefficient:.3f}), cohesion c = {1e-6 * fit.cohesion:.1f} MPa;",
        f"* σc = {1e-6 * fit.ucs:.1f} MPa, k = {fit.slope:.3f}, rms residual of σ1 "
        f"{1e-6 * fit.rms:.1f} MPa.",
    ]
    if left:
        lines += ["", "Left out (no peak reached, a lower bound of the strength): "
                  + ", ".join(left) + "."]  # fmt: skip
    return lines


def markdown(measurements, table, figures, out, seconds, fit, markdown_table) -> str:
    """``report.md`` of triaxial runs."""
    labels = [m.label for m in measurements]
    lines = ["# labquake report: triaxial calibration", ""]
    for m in measurements:
        lines.append(f"* **{m.label}** (`{m.path}`): {_scale_line(m)}.")
    lines += [
        "",
        "Paper: Mollon, Aubry & Schubnel, Section II: the discrete model of Carrara marble "
        "calibrated on the triaxial tests of Fredrich et al. (1989) at σ3 = 5, 40, 120 and "
        "190 MPa (Table 1, Figures 2–4). Its text gives the failure strains and the "
        "qualitative features; its stresses are only in its Figure 2, so the strengths "
        "here are compared with nothing but each other. Every run value is computed from "
        "the files by labquake.stats; 'not available' says what the files lack.",
        "",
        *markdown_table(table, labels),
        "",
        "## Against the paper's text",
        "",
        *_against_paper(measurements),
    ]
    if len(measurements) > 1:
        lines += ["", "## Mohr–Coulomb envelope of the peaks", "",
                  *_envelope_lines(fit, measurements)]  # fmt: skip
    lines += ["", "## Figures"]
    for m in measurements:
        if len(measurements) > 1:
            lines += ["", f"### {m.label}"]
        lines += _figure_lines(figures[m.label], TRIAXIAL_FIGURES, out)
    if len(measurements) > 1 and "campaign" in figures:
        lines += ["", "### The runs together"]
        lines += _figure_lines(figures["campaign"], COMBINED_FIGURES, out)
    lines += ["", f"Written in {seconds['total']:.1f} s."]
    return "\n".join(lines) + "\n"
