"""Accuracy of the labquake.stats estimators against sample size (bias, spread, coverage).

Run ``python benchmarks/bench_stats.py`` (``--quick`` for fewer repeats). Prints Markdown
tables: for each estimator and sample size, the mean bias, the spread (standard deviation)
of the estimates over independent synthetic samples with known truth, the median reported
standard error, the coverage of the ±2σ interval, and the median time per call. Seeds are
fixed, so the tables are reproducible.
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np
from scipy import special

from labquake.stats import (
    b_value,
    correlation_length,
    damage_thickness,
    fit_power_law,
    linear_growth,
    mc_b_stability,
    mc_gft,
    mc_ks,
    mc_maxc,
    omori_fit,
    simulate_magnitudes,
    simulate_omori,
)


def table(title, header, rows):
    print(f"\n### {title}\n")
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" for _ in header) + "|")
    for row in rows:
        print("| " + " | ".join(row) + " |")


def timed(fn, *args, **kwargs):
    t0 = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - t0


def bench_b_value(reps):
    rows = []
    for b in (0.5, 1.0, 1.5):
        for n in (50, 100, 200, 500, 1000, 5000):
            for method in ("classic", "utsu", "positive"):
                rng = np.random.default_rng(1000 * n + int(10 * b))
                est, err, dts = [], [], []
                for _ in range(reps):
                    m = simulate_magnitudes(n, b, 1.0, 0.1, seed=rng)
                    r, dt = timed(b_value, m, 1.0, 0.1, method)
                    est.append(r.b), err.append(r.std), dts.append(dt)
                est, err = np.array(est), np.array(err)
                cover = np.mean(np.abs(est - b) < 2 * err)
                rows.append([f"{b}", f"{n}", method, f"{est.mean() - b:+.4f}", f"{est.std():.4f}",
                             f"{np.median(err):.4f}", f"{cover:.3f}",
                             f"{1e6 * np.median(dts):.0f}"])  # fmt: skip
    table(
        f"b-value (delta_m = 0.1, mc = 1.0; {reps} samples per row; N = magnitudes drawn)",
        ["b", "N", "method", "bias", "spread", "median σ (Shi-Bolt)", "±2σ coverage", "µs/call"],
        rows,
    )


def incomplete(n, b, mc_true, rng):
    m = simulate_magnitudes(n, b, mc_true - 1.0, 0.1, seed=rng)
    p = np.where(m >= mc_true - 0.05, 1.0, special.ndtr((m - (mc_true - 0.3)) / 0.1))
    return m[rng.random(m.size) < p]


def bench_mc(reps):
    rows = []
    mc_true = 1.5
    methods = {
        "maxc (+0.2)": lambda m, s: mc_maxc(m, 0.1),
        "KS (refit, p 0.1)": lambda m, s: mc_ks(m, 0.1, refit=True, n_sim=300, seed=s),
        "KS (SeismoStats)": lambda m, s: mc_ks(m, 0.1, n_sim=300, seed=s),
        "b-stability": lambda m, s: mc_b_stability(m, 0.1),
        "GFT 95 %": lambda m, s: mc_gft(m, 0.1, level=0.95),
    }
    for n_complete in (200, 1000, 5000):
        n = int(n_complete * 10)  # magnitudes drawn from mc_true - 1; ~1/10 above mc_true
        for name, fn in methods.items():
            rng = np.random.default_rng(n_complete)
            found, dts = [], []
            for k in range(reps):
                m = incomplete(n, 1.0, mc_true, rng)
                r, dt = timed(fn, m, k)
                found.append(r), dts.append(dt)
            found = np.array(found)
            ok = np.isfinite(found)
            near = np.mean(np.abs(found[ok] - mc_true) <= 0.1 + 1e-9)
            rows.append([f"{n_complete}", name, f"{np.nanmean(found) - mc_true:+.3f}",
                         f"{np.nanstd(found):.3f}", f"{near:.2f}", f"{1 - ok.mean():.2f}",
                         f"{1e3 * np.median(dts):.1f}"])  # fmt: skip
    table(
        f"Completeness (true Mc = {mc_true}, b = 1, normal detection ramp below; "
        f"{reps} catalogues)",
        ["events ≥ Mc", "method", "bias", "spread", "within 1 bin", "no answer", "ms/call"],
        rows,
    )


def bench_omori(reps):
    rows = []
    c, p, T = 0.01, 1.1, 100.0
    A = ((T + c) ** (1 - p) - c ** (1 - p)) / (1 - p)
    for n in (100, 300, 1000, 3000):
        K = n / A
        rng = np.random.default_rng(n)
        fits, dts = [], []
        for _ in range(reps):
            f, dt = timed(omori_fit, simulate_omori(K, c, p, 0.0, T, seed=rng), 0.0, T)
            fits.append((f.K, f.c, f.p, f.K_err, f.c_err, f.p_err)), dts.append(dt)
        a = np.array(fits)
        for j, (name, truth) in enumerate((("K", K), ("c", c), ("p", p))):
            cover = np.mean(np.abs(a[:, j] - truth) < 2 * a[:, 3 + j])
            rows.append([f"{n}", name, f"{truth:.4g}", f"{(a[:, j].mean() - truth) / truth:+.3f}",
                         f"{a[:, j].std() / truth:.3f}", f"{np.median(a[:, 3 + j]) / truth:.3f}",
                         f"{cover:.3f}", f"{1e3 * np.median(dts):.1f}"])  # fmt: skip
    table(
        f"Omori-Utsu MLE (c = {c} s, p = {p}, window [0, {T}] s; {reps} sequences)",
        ["expected N", "param", "truth", "rel. bias", "rel. spread", "median rel. σ",
         "±2σ coverage", "ms/fit"],
        rows,
    )  # fmt: skip


def bench_power_law(reps):
    rows = []
    for n in (10, 30, 100, 300):
        rng = np.random.default_rng(n)
        est, err = [], []
        for _ in range(reps):
            x = 10 ** rng.uniform(-4, -2, n)
            f = fit_power_law(x, 1e12 * x**2 * 10 ** rng.normal(0, 0.3, n))
            est.append(f.exponent), err.append(f.exponent_err)
        est, err = np.array(est), np.array(err)
        rows.append([f"{n}", f"{est.mean() - 2:+.4f}", f"{est.std():.4f}", f"{np.median(err):.4f}",
                     f"{np.mean(np.abs(est - 2) < 2 * err):.3f}"])  # fmt: skip
    table(
        f"Power-law exponent (moment ∝ extent^2, 0.3 decade scatter, 2 decades; {reps} samples)",
        ["N events", "bias", "spread", "median σ", "±2σ coverage"],
        rows,
    )


def bench_thickness(reps):
    rows = []
    half, decay = 40e-6, 20e-6
    truth = 2 * (half + decay * math.sqrt(2 * math.log(2.5)))
    for dz in (10e-6, 5e-6, 2e-6, 1e-6, 0.5e-6):
        errs = []
        rng = np.random.default_rng(int(1e7 * dz))
        for _ in range(reps):
            z = np.arange(-400e-6, 400e-6, dz) + rng.uniform(0, dz)  # random grid phase
            outside = np.maximum(np.abs(z) - half, 0.0)
            errs.append(damage_thickness(np.exp(-(outside**2) / (2 * decay**2)), z) - truth)
        errs = np.array(errs)
        rows.append(
            [f"{1e6 * dz:g}", f"{1e6 * errs.mean():+.4f}", f"{1e6 * np.abs(errs).max():.4f}"]
        )
    table(
        f"Damage thickness of a plateau + Gaussian profile (T_D = {1e6 * truth:.2f} µm; "
        f"{reps} grid phases)",
        ["dz [µm]", "bias [µm]", "max abs error [µm]"],
        rows,
    )
    rows = []
    for n in (30, 60, 120, 240):
        rng = np.random.default_rng(n)
        x = np.linspace(0, 0.02, n)
        est, err, starts = [], [], []
        for _ in range(reps):
            y = np.where(x < 0.0048, 2e-4 * x, 0.0)
            y = np.where((x >= 0.0048) & (x < 0.008), 0.96e-6 + (x - 0.0048) * 0.02, y)
            y = np.where(x >= 0.008, 0.96e-6 + 0.0032 * 0.02 + (x - 0.008) * 5e-3, y)
            f = linear_growth(x, y + rng.normal(0, 0.5e-6, n))
            est.append(f.rate), err.append(f.rate_err), starts.append(f.x_start)
        est, err = np.array(est), np.array(err)
        rows.append([f"{n}", f"{(est.mean() - 5e-3) / 5e-3:+.4f}", f"{est.std() / 5e-3:.4f}",
                     f"{np.mean(np.abs(est - 5e-3) < 2 * err):.3f}",
                     f"{1e3 * np.median(starts):.2f}"])  # fmt: skip
    table(
        f"Growth rate on the automatically detected mature stage (true rate 5e-3 m/strain from "
        f"strain 8e-3, noise 0.5 µm; {reps} series)",
        ["snapshots", "rel. bias", "rel. spread", "±2σ coverage", "median stage start [1e-3]"],
        rows,
    )


def bench_correlation(reps):
    rows = []
    length = 10.0
    phi = math.exp(-1 / length)
    for n in (500, 2000, 10000):
        rng = np.random.default_rng(n)
        e = rng.normal(size=(reps, n))
        a = np.empty_like(e)
        a[:, 0] = e[:, 0]
        for i in range(1, n):
            a[:, i] = phi * a[:, i - 1] + math.sqrt(1 - phi * phi) * e[:, i]
        sig = np.full_like(a, 1e8)
        ell, dt = timed(correlation_length, sig * (0.3 + 0.02 * a), sig, 1e-6 * np.arange(n))
        ell = ell / (length * 1e-6)
        rows.append(
            [f"{n}", f"{ell.mean() - 1:+.3f}", f"{ell.std():.3f}", f"{1e3 * dt / reps:.2f}"]
        )
    table(
        f"Correlation length of an exponentially correlated stress ratio (L = {length:g} "
        f"stations; {reps} faults)",
        ["stations", "rel. bias", "rel. spread", "ms/fault"],
        rows,
    )


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats (a smoke run)")
    args = parser.parse_args(argv)
    scale = 0.1 if args.quick else 1.0
    bench_b_value(max(20, int(1000 * scale)))
    bench_mc(max(5, int(40 * scale)))
    bench_omori(max(10, int(200 * scale)))
    bench_power_law(max(20, int(1000 * scale)))
    bench_thickness(max(10, int(100 * scale)))
    bench_correlation(max(5, int(50 * scale)))


if __name__ == "__main__":
    main()
