"""Numba kernels of slip-event detection (trusted inputs; see :mod:`labquake.catalog.detect`).

Only ``@njit(cache=True)`` functions live here.  Each has a slow, obvious reference in
``tests/test_detect_kernels.py``.
"""

import numpy as np
from numba import njit

# Columns of the measurement matrix written by ``measure_events``.
F_T_START = 0
F_T_END = 1
F_T_HYPO = 2
F_X_HYPO = 3
F_X_MIN = 4
F_X_MAX = 5
F_SLIP_MEAN = 6
F_SLIP_MAX = 7
F_PEAK = 8
F_POTENCY = 9  # integral of slip dx [m^2]; moment = G W potency
F_DSA = 10
F_DSE = 11
F_ER = 12  # energies per width [J/m]
F_EG = 13
F_ED = 14
F_EH = 15
F_VR = 16
F_NSTA = 17
F_NSAMP = 18
F_GAP = 19
F_TRUNC = 20  # what cuts the event: a sum of the TRUNC_* flags (0: nothing)
F_SLOW = 21  # fitted slowness of the front [s/m] (NaN with fewer than 3 stations)
F_SLOW_SE = 22  # its standard error [s/m]
N_FIELDS = 23

# what truncates an event (F_TRUNC is their sum)
TRUNC_RECORD_START = 1
TRUNC_RECORD_END = 2
TRUNC_FIRST_STATION = 4
TRUNC_LAST_STATION = 8
TRUNC_GAP = 16


@njit(cache=True)
def fill_short_gaps(v, max_gap):
    """Fill NaN runs of at most ``max_gap`` samples along axis 0, in place, by linear interpolation.

    A run is filled only when it has a finite sample on both sides inside the array, so runs
    touching the array's first or last row stay NaN.  Returns the number of samples filled.
    """
    nt, nx = v.shape
    filled = 0
    if max_gap <= 0:
        return 0
    for j in range(nx):
        i = 0
        while i < nt:
            if np.isnan(v[i, j]):
                k = i
                while k < nt and np.isnan(v[k, j]):
                    k += 1
                # NaN run is [i, k)
                if i > 0 and k < nt and k - i <= max_gap:
                    a = v[i - 1, j]
                    b = v[k, j]
                    n = k - i + 1
                    for m in range(i, k):
                        f = (m - i + 1) / n
                        v[m, j] = a + f * (b - a)
                        filled += 1
                i = k
            else:
                i += 1
    return filled


@njit(cache=True)
def _crossing_time(v_prev, v_now, t_prev, t_now, level):
    """Time at which a signal rising from ``v_prev`` (< level) to ``v_now`` crosses ``level``."""
    if not (v_prev < level) or not (v_now > v_prev):
        return t_now
    return t_prev + (level - v_prev) / (v_now - v_prev) * (t_now - t_prev)


@njit(cache=True)
def _window_mean(tau, j, a, b):
    """Mean of the finite ``tau[a:b, j]`` (NaN when none is)."""
    total = 0.0
    n = 0
    for i in range(a, b):
        if np.isfinite(tau[i, j]):
            total += tau[i, j]
            n += 1
    return total / n if n > 0 else np.nan


@njit(cache=True)
def measure_events(
    v,
    tau,
    has_tau,
    lab,
    nan_orig,
    t,
    wt,
    x,
    wx,
    threshold,
    threshold_off,
    ev_label,
    ev_r0,
    ev_r1,
    ev_c0,
    ev_c1,
    row_is_record_start,
    row_is_record_end,
    out,
    tau_off=0,
    window=1,
):
    """Measure events given their labels and bounding boxes.

    Parameters
    ----------
    v : ndarray (nt, nx)
        Slip rate with short NaN gaps filled [m/s].
    tau : ndarray (nt, nx)
        Shear stress [Pa] (ignored if ``has_tau`` is False; pass a (1, 1) array).
    lab : ndarray of int (nt, nx)
        Component labels of the grown mask (0 = background).
    nan_orig : ndarray of bool (nt, nx)
        Samples that were NaN in the input (filled or not).
    t, wt : ndarray (nt,)
        Sample times and tributary durations of the rows.
    x, wx : ndarray (nx,)
        Station positions and tributary lengths.
    ev_label, ev_r0, ev_r1, ev_c0, ev_c1 : ndarray of int (n_ev,)
        Label and bounding box (half-open rows [r0, r1), columns [c0, c1)) of each event.
    row_is_record_start, row_is_record_end : bool
        Whether row 0 / row nt-1 of the arrays are the first / last sample of the record.
    out : ndarray (n_ev, N_FIELDS)
        Filled with the measurements (see the ``F_*`` constants).
    """
    nt, nx = v.shape
    n_ev = ev_label.shape[0]
    for e in range(n_ev):
        lbl = ev_label[e]
        r0 = ev_r0[e]
        r1 = ev_r1[e]
        c0 = ev_c0[e]
        c1 = ev_c1[e]
        ncol = c1 - c0
        first = np.full(ncol, -1, np.int64)
        last = np.full(ncol, -1, np.int64)
        arrival = np.full(ncol, np.nan)
        n_samp = 0
        peak = -np.inf
        gap = False
        # Pass 1: event pixels -> per-station span, peak, count, hypocentre row.
        hypo_row = nt
        for i in range(r0, r1):
            for jj in range(ncol):
                j = c0 + jj
                if lab[i, j] == lbl and v[i, j] > threshold_off:
                    if first[jj] < 0:
                        first[jj] = i
                    last[jj] = i
                    n_samp += 1
                    if v[i, j] > peak:
                        peak = v[i, j]
                    if v[i, j] > threshold and i < hypo_row:
                        hypo_row = i
                    if nan_orig[i, j]:
                        gap = True
        # Missing samples next to the event (long gaps left NaN) also flag it.
        trunc_gap = False
        for i in range(max(r0 - 1, 0), min(r1 + 1, nt)):
            for j in range(max(c0 - 1, 0), min(c1 + 1, nx)):
                if nan_orig[i, j]:
                    # only count NaN samples 8-adjacent to an event pixel
                    for di in range(-1, 2):
                        for dj in range(-1, 2):
                            ii = i + di
                            jj2 = j + dj
                            if ii < r0 or ii >= r1 or jj2 < c0 or jj2 >= c1:
                                continue
                            if lab[ii, jj2] == lbl and v[ii, jj2] > threshold_off:
                                gap = True
                                if np.isnan(v[i, j]):
                                    trunc_gap = True
        # Hypocentre: among stations above threshold on the first such row, the earliest
        # interpolated crossing of `threshold`; exact ties -> their mean position.
        best_tc = np.inf
        x_sum = 0.0
        n_tie = 0
        for jj in range(ncol):
            j = c0 + jj
            i = hypo_row
            if lab[i, j] == lbl and v[i, j] > threshold:
                if i > 0 and v[i - 1, j] < threshold:
                    tc = _crossing_time(v[i - 1, j], v[i, j], t[i - 1], t[i], threshold)
                else:
                    tc = t[i]
                if tc < best_tc:
                    best_tc = tc
                    x_sum = x[j]
                    n_tie = 1
                elif tc == best_tc:
                    x_sum += x[j]
                    n_tie += 1
        x_hypo = x_sum / n_tie
        t_hypo = t[hypo_row]
        # Pass 2: per-station integrals over the span [first, last].
        slip_sum_w = 0.0
        w_sum = 0.0
        w_tau = 0.0
        slip_tau = 0.0
        slip_max = 0.0
        dsa_num = 0.0
        dse_num = 0.0
        er = 0.0
        eg = 0.0
        ed = 0.0
        eh = 0.0
        n_sta = 0
        x_min = np.inf
        x_max = -np.inf
        tau_missing = False  # a stress sample missing where the slip rate is not
        for jj in range(ncol):
            if first[jj] < 0:
                continue
            j = c0 + jj
            n_sta += 1
            if x[j] < x_min:
                x_min = x[j]
            if x[j] > x_max:
                x_max = x[j]
            i0 = first[jj]
            i1 = last[jj]
            # front arrival: crossing of threshold_off before the first event sample
            if i0 > 0:
                arrival[jj] = _crossing_time(
                    v[i0 - 1, j], v[i0, j], t[i0 - 1], t[i0], threshold_off
                )
            else:
                arrival[jj] = t[i0]
            # missing samples (a NaN run longer than max_gap inside the span) add nothing:
            # the event is then flagged truncated, its integrals are lower bounds
            slip = 0.0
            for i in range(i0, i1 + 1):
                if np.isfinite(v[i, j]):
                    slip += v[i, j] * wt[i]
            if slip > slip_max:
                slip_max = slip
            slip_sum_w += slip * wx[j]
            w_sum += wx[j]
            if has_tau:
                # tau's rows are v's shifted by tau_off; the stress before and after the
                # span is the mean of up to `window` samples on each side
                ta = i0 + tau_off
                tb = i1 + tau_off
                ntau = tau.shape[0]
                tau0 = _window_mean(tau, j, max(ta - window, 0), ta) if ta > 0 else tau[ta, j]
                tau1 = (_window_mean(tau, j, tb + 1, min(tb + 1 + window, ntau))
                        if tb + 1 < ntau else tau[tb, j])  # fmt: skip
                tau_min = np.inf
                for i in range(i0, i1 + 1):
                    if tau[i + tau_off, j] < tau_min:  # NaN compares False: skipped
                        tau_min = tau[i + tau_off, j]
                e_d = 0.0
                e_r = 0.0
                e_g = 0.0
                tmean = 0.5 * (tau0 + tau1)
                for i in range(i0, i1 + 1):
                    ti = tau[i + tau_off, j]
                    if np.isfinite(v[i, j]):
                        if not np.isfinite(ti):
                            # (a sample missing from both, its slip rate filled, adds
                            # nothing, as to the slip: the event is flagged gap already)
                            tau_missing = tau_missing or not nan_orig[i, j]
                            continue
                        p = v[i, j] * wt[i]
                        e_d += ti * p
                        e_r += (tmean - ti) * p
                        e_g += (ti - tau_min) * p
                if np.isfinite(tau_min):
                    ed += e_d * wx[j]
                    eg += e_g * wx[j]
                    eh += tau_min * slip * wx[j]
                # stress drops and E_R need the stress before and after the span
                if np.isfinite(tau0) and np.isfinite(tau1):
                    er += e_r * wx[j]
                    dsa_num += (tau0 - tau1) * wx[j]
                    dse_num += (tau0 - tau1) * slip * wx[j]
                    w_tau += wx[j]
                    slip_tau += slip * wx[j]
        # Rupture velocity: least squares of arrival time on hypocentral distance.
        sr = 0.0
        st = 0.0
        n_fit = 0
        for jj in range(ncol):
            if first[jj] >= 0:
                sr += abs(x[c0 + jj] - x_hypo)
                st += arrival[jj]
                n_fit += 1
        vr = np.nan
        slow = np.nan
        slow_se = np.nan
        if n_fit >= 3:
            mr = sr / n_fit
            mt = st / n_fit
            srr = 0.0
            srt = 0.0
            stt = 0.0
            dt_sum = 0.0
            for jj in range(ncol):
                if first[jj] >= 0:
                    j = c0 + jj
                    dr = abs(x[j] - x_hypo) - mr
                    dta = arrival[jj] - mt
                    srr += dr * dr
                    srt += dr * dta
                    stt += dta * dta
                    # the interval the arrival was interpolated in (at the first row,
                    # the one after it: the arrival is known only to precede it)
                    i0 = first[jj]
                    if i0 > 0:
                        dt_sum += t[i0] - t[i0 - 1]
                    elif nt > 1:
                        dt_sum += t[1] - t[0]
                    else:
                        dt_sum += wt[0]
            # a slope lost in rounding (all arrivals equal) is no slope: NaN, not 1e33 m/s
            if srr > 0.0 and srt > 1e-9 * np.sqrt(srr * stt):
                vr = srr / srt
            if srr > 0.0:
                # slowness and its standard error: the arrivals' scatter about the line,
                # and never less than the sampling's (an arrival interpolated within a
                # sample interval dt is known to about dt / sqrt(12))
                slow = srt / srr
                var = max(stt - slow * srt, 0.0) / (n_fit - 2)
                dt_mean = dt_sum / n_fit
                var = max(var, dt_mean * dt_mean / 12.0)
                slow_se = np.sqrt(var / srr)
        # Event rows actually used (bbox rows may include rows outside the event)
        i_first = nt
        i_last = -1
        for jj in range(ncol):
            if first[jj] >= 0:
                if first[jj] < i_first:
                    i_first = first[jj]
                if last[jj] > i_last:
                    i_last = last[jj]
        trunc = 0
        if i_first == 0 and row_is_record_start:
            trunc += TRUNC_RECORD_START
        if i_last == nt - 1 and row_is_record_end:
            trunc += TRUNC_RECORD_END
        if x_min == x[0]:
            trunc += TRUNC_FIRST_STATION
        if x_max == x[nx - 1]:
            trunc += TRUNC_LAST_STATION
        if trunc_gap:
            trunc += TRUNC_GAP
        out[e, F_T_START] = t[i_first]
        out[e, F_T_END] = t[i_last]
        out[e, F_T_HYPO] = t_hypo
        out[e, F_X_HYPO] = x_hypo
        out[e, F_X_MIN] = x_min
        out[e, F_X_MAX] = x_max
        out[e, F_SLIP_MEAN] = slip_sum_w / w_sum if w_sum > 0 else np.nan
        out[e, F_SLIP_MAX] = slip_max
        out[e, F_PEAK] = peak
        out[e, F_POTENCY] = slip_sum_w
        if has_tau:
            out[e, F_DSA] = dsa_num / w_tau if w_tau > 0 else np.nan
            out[e, F_DSE] = dse_num / slip_tau if slip_tau != 0 else np.nan
            # the energies integrate the stress over the slip: a stress sample missing
            # where the slip rate is not leaves them unknown (NaN, the event flagged gap);
            # the stress drops take the stress before and after, where it is finite
            out[e, F_ER] = np.nan if tau_missing else er
            out[e, F_EG] = np.nan if tau_missing else eg
            out[e, F_ED] = np.nan if tau_missing else ed
            out[e, F_EH] = np.nan if tau_missing else eh
        else:
            for f in range(F_DSA, F_EH + 1):
                out[e, f] = np.nan
        out[e, F_VR] = vr
        out[e, F_SLOW] = slow
        out[e, F_SLOW_SE] = slow_se
        out[e, F_NSTA] = n_sta
        out[e, F_NSAMP] = n_samp
        out[e, F_GAP] = 1.0 if gap or tau_missing else 0.0
        out[e, F_TRUNC] = trunc


@njit(cache=True)
def first_seed_pixels(lab, v, threshold, n_labels):
    """First sample above ``threshold`` of each label, in raster (time-major) order.

    Returns ``(rows, cols)`` of shape (n_labels + 1,), -1 for labels without a seed (and
    for the background label 0).  Memory is O(n_labels), whatever the number of seeds.
    """
    nt, nx = lab.shape
    rows = np.full(n_labels + 1, -1, np.int64)
    cols = np.full(n_labels + 1, -1, np.int64)
    for i in range(nt):
        for j in range(nx):
            lbl = lab[i, j]
            if lbl > 0 and rows[lbl] < 0 and v[i, j] > threshold:
                rows[lbl] = i
                cols[lbl] = j
    return rows, cols
