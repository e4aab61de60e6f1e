"""Slow, obvious reference of event detection and measurement (pure Python + numpy).

Written from the definitions in docs/physics.md ("Events") and the detect_events docstring,
independently of the kernels: breadth-first search on the sample graph instead of
scipy.ndimage, per-event loops instead of bounding-box kernels.
"""

from collections import deque

import numpy as np


def tributary(t):
    t = np.asarray(t, float)
    w = np.zeros_like(t)
    for i in range(len(t)):
        lo = t[i - 1] if i > 0 else t[i]
        hi = t[i + 1] if i + 1 < len(t) else t[i]
        w[i] = (hi - lo) / 2
    return w


def fill_gaps(v, max_gap):
    v = v.copy()
    nt, nx = v.shape
    for j in range(nx):
        i = 0
        while i < nt:
            if np.isnan(v[i, j]):
                k = i
                while k < nt and np.isnan(v[k, j]):
                    k += 1
                if i > 0 and k < nt and k - i <= max_gap:
                    for m in range(i, k):
                        v[m, j] = v[i - 1, j] + (m - i + 1) / (k - i + 1) * (v[k, j] - v[i - 1, j])
                i = k
            else:
                i += 1
    return v


def components(v, thr, thr_off, merge_samples=0, merge_stations=0, connectivity=2):
    """Seeded components (lists of (i, j)) under the merge rule of detect_events."""
    nt, nx = v.shape
    with np.errstate(invalid="ignore"):
        off = v > thr_off
        on = v > thr
    ms, mx = merge_samples, merge_stations

    def linked(di, dj):
        di, dj = abs(di), abs(dj)
        if connectivity == 2:
            return di <= ms + 1 and dj <= mx + 1
        return (di <= ms + 1 and dj <= mx) or (di <= ms and dj <= mx + 1)

    seen = np.zeros_like(off)
    out = []
    for i0 in range(nt):
        for j0 in range(nx):
            if not off[i0, j0] or seen[i0, j0]:
                continue
            comp, queue = [], deque([(i0, j0)])
            seen[i0, j0] = True
            while queue:
                i, j = queue.popleft()
                comp.append((i, j))
                for ii in range(max(i - ms - 1, 0), min(i + ms + 2, nt)):
                    for jj in range(max(j - mx - 1, 0), min(j + mx + 2, nx)):
                        if off[ii, jj] and not seen[ii, jj] and linked(ii - i, jj - j):
                            seen[ii, jj] = True
                            queue.append((ii, jj))
            if any(on[i, j] for i, j in comp):
                out.append(comp)
    return out


def _cross(vp, vn, tp, tn, level):
    if vp < level and vn > vp:
        return tp + (level - vp) / (vn - vp) * (tn - tp)
    return tn


def measure(comp, v, tau, nan_orig, t, x, thr, thr_off, G, W):
    nt, nx = v.shape
    wt, wx = tributary(t), tributary(x)
    pix = set(comp)
    rows = sorted({i for i, _ in comp})
    stations = sorted({j for _, j in comp})
    seed_rows = [i for i, j in comp if v[i, j] > thr]
    h = min(seed_rows)
    cand = [(j, _cross(v[h - 1, j], v[h, j], t[h - 1], t[h], thr) if h > 0 else t[h])
            for (i, j) in comp if i == h and v[i, j] > thr]  # fmt: skip
    best = min(c for _, c in cand)
    x_hypo = float(np.mean([x[j] for j, c in cand if c == best]))
    slips, tau0s, tau1s, arrivals = {}, {}, {}, {}
    ed = er = eg = eh = 0.0
    for j in stations:
        mine = [i for i in range(nt) if (i, j) in pix]
        i0, i1 = min(mine), max(mine)
        span = range(i0, i1 + 1)
        ok = [i for i in span if np.isfinite(v[i, j])]  # missing samples add nothing
        slips[j] = sum(v[i, j] * wt[i] for i in ok)
        arrivals[j] = _cross(v[i0 - 1, j], v[i0, j], t[i0 - 1], t[i0], thr_off) if i0 > 0 else t[i0]
        if tau is not None:
            t0 = tau[i0 - 1, j] if i0 > 0 else tau[i0, j]
            t1 = tau[i1 + 1, j] if i1 + 1 < nt else tau[i1, j]
            okt = [i for i in ok if np.isfinite(tau[i, j])]
            finite_tau = [tau[i, j] for i in span if np.isfinite(tau[i, j])]
            if finite_tau:
                tmin = min(finite_tau)
                ed += wx[j] * sum(tau[i, j] * v[i, j] * wt[i] for i in okt)
                eg += wx[j] * sum((tau[i, j] - tmin) * v[i, j] * wt[i] for i in okt)
                eh += wx[j] * tmin * slips[j]
            if np.isfinite(t0) and np.isfinite(t1):
                tau0s[j], tau1s[j] = t0, t1
                er += wx[j] * sum(((t0 + t1) / 2 - tau[i, j]) * v[i, j] * wt[i] for i in okt)
    L = sum(wx[j] for j in stations)
    potency = sum(slips[j] * wx[j] for j in stations)
    r = np.array([abs(x[j] - x_hypo) for j in stations])
    ta = np.array([arrivals[j] for j in stations])
    vr = lo = hi = np.nan
    fitted = False
    if len(stations) >= 3:
        slope_num = np.sum((r - r.mean()) * (ta - ta.mean()))
        slope_den = np.sum((r - r.mean()) ** 2)
        spread = np.sum((ta - ta.mean()) ** 2)
        if slope_den > 0 and slope_num > 1e-9 * np.sqrt(slope_den * spread):
            vr = slope_den / slope_num
        if slope_den > 0:
            # the 95 % interval of the speed: slowness s +- k se, the arrivals' scatter
            # floored at the sampling's, dt^2 / 12 (dt: the interval each arrival is in),
            # k Student's on n - 2 degrees of freedom; resolved within a factor 2
            from scipy.stats import t as student_t

            fitted = True
            s = slope_num / slope_den
            scatter = max(spread - s * slope_num, 0.0) / (len(stations) - 2)
            firsts = [min(i for i in range(nt) if (i, j) in pix) for j in stations]
            dt = np.mean([t[i] - t[i - 1] if i > 0 else (t[1] - t[0] if nt > 1 else wt[0])
                          for i in firsts])
            se = np.sqrt(max(scatter, dt**2 / 12) / slope_den)
            k = student_t.ppf(0.975, len(stations) - 2)
            lo = 1 / (s + k * se) if s > 0 else np.nan
            hi = 1 / (s - k * se) if s - k * se > 0 else np.nan
            if not hi <= 2 * lo:  # (NaN: unbounded, unresolved)
                vr = np.nan
    nan = np.nan
    touches_nan = any(
        nan_orig[ii, jj]
        for i, j in comp
        for ii in range(max(i - 1, 0), min(i + 2, nt))
        for jj in range(max(j - 1, 0), min(j + 2, nx))
    )
    long_gap = any(
        np.isnan(v[ii, jj])
        for i, j in comp
        for ii in range(max(i - 1, 0), min(i + 2, nt))
        for jj in range(max(j - 1, 0), min(j + 2, nx))
    )
    return {
        "t_start": t[rows[0]],
        "t_end": t[rows[-1]],
        "t_hypo": t[h],
        "x_hypo": x_hypo,
        "x_min": x[stations[0]],
        "x_max": x[stations[-1]],
        "slip_mean": potency / L if L > 0 else nan,
        "slip_max": max(0.0, *slips.values()) if slips else 0.0,
        "peak_slip_rate": max(v[i, j] for i, j in comp),
        "moment": G * W * potency,
        "stress_drop": (
            sum((tau0s[j] - tau1s[j]) * wx[j] for j in tau0s) / sum(wx[j] for j in tau0s)
            if tau is not None and tau0s
            else nan
        ),
        "stress_drop_energy": (
            sum((tau0s[j] - tau1s[j]) * slips[j] * wx[j] for j in tau0s)
            / sum(slips[j] * wx[j] for j in tau0s)
            if tau is not None and tau0s
            else nan
        ),
        "energy_dissipated": W * ed if tau is not None else nan,
        "energy_radiated": W * er if tau is not None else nan,
        "energy_fracture": W * eg if tau is not None else nan,
        "energy_heat": W * eh if tau is not None else nan,
        "rupture_velocity": vr,
        "rupture_velocity_min": lo,
        "rupture_velocity_max": hi,
        "rupture_velocity_unresolved": fitted and bool(np.isnan(vr)),
        "n_stations": len(stations),
        "n_samples": len(comp),
        "gap": touches_nan,
        "truncated": rows[0] == 0
        or rows[-1] == nt - 1
        or stations[0] == 0
        or stations[-1] == nx - 1
        or long_gap,
        "truncated_by": ", ".join(
            name for cut, name in ((rows[0] == 0, "record start"),
                                   (rows[-1] == nt - 1, "record end"),
                                   (stations[0] == 0, "first station"),
                                   (stations[-1] == nx - 1, "last station"),
                                   (long_gap, "gap")) if cut
        ) or "none",
    }


def reference_catalogue(v_raw, tau, t, x, thr, thr_off, G, W, max_gap=1, **merge):
    nan_orig = np.isnan(v_raw)
    v = fill_gaps(v_raw, max_gap)
    events = [measure(c, v, tau, nan_orig, t, x, thr, thr_off, G, W)
              for c in components(v, thr, thr_off, **merge)]  # fmt: skip
    events.sort(key=lambda e: (e["t_start"], e["x_min"], e["t_hypo"]))
    return events
