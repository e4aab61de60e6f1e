"""Synthetic ruptures on a sampled fault, with ground truth.

Every generator returns ``(ds, truth)``: ``ds`` is a run-file Dataset (contract v1, root
group) with ``slip_rate``, ``slip`` and ``shear_stress`` on ``(time, x)``, and ``truth`` is a
catalogue table with the columns of :func:`labquake.catalog.detect_events`, computed from the
continuous kinematic model (not from the samples).

Kinematic model of one rupture (:class:`Rupture`): the front leaves the hypocentre
``(t0, x0)`` at the rupture velocity ``v_r`` towards both arrest ends ``x_left <= x0 <=
x_right`` (unilateral when the hypocentre sits at an end) and reaches station ``x`` at
:math:`t_a(x) = t_0 + |x - x_0| / v_r`.  The station then slips at the constant rate ``V0``
for a rise time :math:`T(x)`:

- ``"crack"``: slip goes on behind the front until the whole rupture heals together once
  the front has reached its farther end, :math:`T(x) = t_0 + R_{max}/v_r + T_0 - t_a(x)`;
- ``"pulse"``: a self-healing pulse of constant rise time :math:`T(x) = T_0`.

The final slip is :math:`D(x) = V_0 T(x)`.  The shear stress weakens linearly with slip from
:math:`\\tau_0(x)` to :math:`\\tau_0 - \\Delta\\tau` over :math:`D(x)` and then stays there,
so the exact event values are :math:`\\Delta\\sigma_A = \\Delta\\sigma_E = \\Delta\\tau`,
:math:`E_D = W \\int D(\\tau_0 - \\Delta\\tau/2)\\,dx`, :math:`E_G = W \\int \\Delta\\tau D/2\\,dx`,
:math:`E_H = W \\int (\\tau_0 - \\Delta\\tau) D\\,dx` and :math:`E_R = 0` (linear weakening
radiates nothing in this energy budget).

Samples hold the *cell average* of the slip rate over the sample's tributary interval, so the
tributary-weighted sums of :func:`~labquake.catalog.detect_events` recover slip exactly except
for the partial cells at the onset and arrest of slip.  The fault integrals of the truth use
the same station tributary lengths as the detector (``shared/PHYSICS.md``, "Events").
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
import xarray as xr

from labquake.data_schema import EVENT_COLUMNS, EXTRA_EVENT_COLUMNS, column_units, time_weights

from .detect import moment_magnitude

SHEAR_MODULUS = 27.1e9  # marble (PHYSICS.md) [Pa]


@dataclass(frozen=True)
class Rupture:
    """One kinematic rupture (SI units).

    Parameters
    ----------
    t0, x0 : float
        Hypocentral time [s] and position [m].
    x_left, x_right : float
        Arrest ends of the rupture [m], ``x_left <= x0 <= x_right``.
    v_r : float
        Rupture velocity [m/s].
    slip_rate : float
        Slip rate V0 behind the front [m/s].
    rise_time : float
        T0 [s]: healing delay of a crack, or the rise time of a pulse.
    stress_drop : float
        Δτ [Pa].
    kind : {"crack", "pulse"}
    """

    t0: float
    x0: float
    x_left: float
    x_right: float
    v_r: float = 3000.0
    slip_rate: float = 1.0
    rise_time: float = 2e-6
    stress_drop: float = 5e6
    kind: str = "crack"

    def __post_init__(self):
        if not (self.x_left <= self.x0 <= self.x_right):
            raise ValueError(
                f"Rupture needs x_left <= x0 <= x_right; got {self.x_left!r}, {self.x0!r}, "
                f"{self.x_right!r}"
            )
        for name in ("v_r", "slip_rate", "rise_time"):
            if not getattr(self, name) > 0:
                raise ValueError(f"Rupture.{name} must be > 0; got {getattr(self, name)!r}")
        if self.kind not in ("crack", "pulse"):
            raise ValueError(f"Rupture.kind must be 'crack' or 'pulse'; got {self.kind!r}")

    def arrival(self, x):
        """Front arrival time at positions ``x`` [s]."""
        return self.t0 + np.abs(np.asarray(x, float) - self.x0) / self.v_r

    def rise(self, x):
        """Rise time T(x) at positions ``x`` inside the rupture [s]."""
        if self.kind == "pulse":
            return np.full(np.shape(x), self.rise_time)
        r_max = max(self.x0 - self.x_left, self.x_right - self.x0)
        return self.t0 + r_max / self.v_r + self.rise_time - self.arrival(x)


def fault_grid(n_stations=200, length=6e-3, n_samples=2000, dt=1e-7, *, jitter_x=0.0,
               jitter_t=0.0, seed=None):
    """Station positions and sample times, optionally non-uniform.

    ``jitter_x`` / ``jitter_t`` in [0, 1) perturb each spacing by a uniform factor in
    ``1 ± jitter/2`` (so positions and times stay strictly increasing).
    """
    rng = np.random.default_rng(seed)
    if not 0 <= jitter_x < 1 or not 0 <= jitter_t < 1:
        raise ValueError(f"jitter_x and jitter_t must be in [0, 1); got {jitter_x!r}, {jitter_t!r}")
    dx = length / (n_stations - 1)
    sx = dx * (1 + jitter_x * (rng.random(n_stations - 1) - 0.5))
    x = np.concatenate([[0.0], np.cumsum(sx)])
    x *= length / x[-1]
    st = dt * (1 + jitter_t * (rng.random(n_samples - 1) - 0.5))
    t = np.concatenate([[0.0], np.cumsum(st)])
    return x, t


def _cells(t):
    """Tributary interval [lo, hi) of each sample."""
    mid = 0.5 * (t[1:] + t[:-1])
    lo = np.concatenate([[t[0]], mid])
    hi = np.concatenate([mid, [t[-1]]])
    return lo, hi


def render(
    ruptures,
    x,
    t,
    *,
    tau_initial=30e6,
    normal_stress=50e6,
    creep_rate=0.0,
    noise=0.0,
    nan_fraction=0.0,
    nan_run=1,
    shear_modulus=SHEAR_MODULUS,
    out_of_plane_width=1.0,
    seed=None,
    dtype=np.float64,
):
    """Render ruptures on a station grid: returns ``(ds, truth)``.

    Parameters
    ----------
    ruptures : sequence of Rupture
    x, t : ndarray
        Station positions [m] and sample times [s], strictly increasing.
    tau_initial : float or ndarray of shape (n_x,)
        Shear stress before any event [Pa].
    normal_stress : float
        Uniform normal stress written as ``normal_stress`` [Pa].
    creep_rate : float
        Background slip rate added everywhere [m/s] (keep it below the detection threshold).
    noise : float
        Standard deviation of additive Gaussian noise on the slip rate [m/s].
    nan_fraction : float
        Fraction of samples set to NaN, in runs of ``nan_run`` samples at a station.
    dtype : numpy dtype
        dtype of the written fields (float32 is accepted by the schema).
    """
    rng = np.random.default_rng(seed)
    x = np.asarray(x, np.float64)
    t = np.asarray(t, np.float64)
    nt, nx = t.size, x.size
    lo, hi = _cells(t)
    width = hi - lo
    wx = time_weights(x)
    v = np.full((nt, nx), float(creep_rate))
    tau = np.broadcast_to(np.asarray(tau_initial, np.float64), (nx,)).copy()
    ramp = np.zeros((nt, nx))  # weakening inside each rupture's time window
    step = np.zeros((nt, nx))  # full stress drop from the first row after the window on
    rows = []
    W, G = float(out_of_plane_width), float(shear_modulus)
    for k, rup in enumerate(sorted(ruptures, key=lambda r: r.t0)):
        cols = np.flatnonzero((x >= rup.x_left) & (x <= rup.x_right))
        if cols.size == 0:
            raise ValueError(f"rupture {k} ({rup}) covers no station")
        xs = x[cols]
        ta = rup.arrival(xs)
        T = rup.rise(xs)
        tb = ta + T
        i0 = max(int(np.searchsorted(hi, ta.min(), side="right")), 0)
        i1 = min(int(np.searchsorted(lo, tb.max(), side="left")), nt)
        if i1 <= i0:
            raise ValueError(f"rupture {k} ({rup}) lies outside the record")
        cl, ch = lo[i0:i1, None], hi[i0:i1, None]
        overlap = np.clip(np.minimum(ch, tb) - np.maximum(cl, ta), 0.0, None)
        with np.errstate(invalid="ignore", divide="ignore"):
            frac = np.where(width[i0:i1, None] > 0, overlap / width[i0:i1, None], 0.0)
        v[i0:i1, cols] += rup.slip_rate * frac
        # stress: linear weakening with slip, i.e. with time for a constant slip rate
        prog = np.clip((t[i0:i1, None] - ta) / T, 0.0, 1.0)
        ramp[i0:i1, cols] += rup.stress_drop * prog
        if i1 < nt:
            step[i1, cols] += rup.stress_drop
        # truth (continuous model, visible part of the record)
        ta_v = np.maximum(ta, t[0])
        tb_v = np.minimum(tb, t[-1])
        D = rup.slip_rate * np.clip(tb_v - ta_v, 0.0, None)
        tau0 = tau[cols]
        w = wx[cols]
        dtau = rup.stress_drop
        potency = np.sum(D * w)
        truncated = (
            bool(ta.min() < t[0] or tb.max() > t[-1])
            or cols[0] == 0
            or cols[-1] == nx - 1
        )
        rows.append(
            {
                "t_start": max(rup.t0, t[0]),
                "t_end": min(tb.max(), t[-1]),
                "t_hypo": rup.t0,
                "x_hypo": rup.x0,
                "x_min": xs[0],
                "x_max": xs[-1],
                "slip_mean": potency / w.sum() if w.sum() > 0 else np.nan,
                "slip_max": D.max(),
                "peak_slip_rate": rup.slip_rate,
                "moment": G * W * potency,
                "stress_drop": dtau,
                "stress_drop_energy": dtau,
                "energy_radiated": 0.0,
                "energy_fracture": W * np.sum(0.5 * dtau * D * w),
                "energy_dissipated": W * np.sum((tau0 - 0.5 * dtau) * D * w),
                "rupture_velocity": rup.v_r,
                "truncated": truncated,
                "energy_heat": W * np.sum((tau0 - dtau) * D * w),
                "n_stations": int(cols.size),
                "n_samples": int(np.count_nonzero(frac > 0)),
                "gap": False,
            }
        )
        tau[cols] -= dtau
    tau_field = np.broadcast_to(np.asarray(tau_initial, np.float64), (nx,)) - ramp
    tau_field -= np.cumsum(step, axis=0)
    if noise > 0:
        v += rng.normal(0.0, noise, v.shape)
    slip = np.cumsum(v * time_weights(t)[:, None], axis=0)
    if nan_fraction > 0:
        n_runs = int(round(nan_fraction * nt * nx / max(nan_run, 1)))
        ri = rng.integers(1, max(nt - nan_run - 1, 2), n_runs)
        rj = rng.integers(0, nx, n_runs)
        for s in range(nan_run):
            v[np.minimum(ri + s, nt - 1), rj] = np.nan
    ds = _dataset(v, slip, tau_field, normal_stress, x, t, G, W, dtype)
    truth = _truth_frame(rows)
    return ds, truth


def _dataset(v, slip, tau, sigma_n, x, t, G, W, dtype):
    def var(a, units, long_name):
        return (("time", "x"), np.asarray(a, dtype), {"units": units, "long_name": long_name})

    return xr.Dataset(
        {
            "slip_rate": var(v, "m/s", "fault-parallel slip rate (upper minus lower side)"),
            "slip": var(slip, "m", "cumulative fault slip"),
            "shear_stress": var(tau, "Pa", "shear stress sigma_nt on the fault"),
            "normal_stress": var(
                np.full(v.shape, sigma_n), "Pa", "normal stress sigma_nn on the fault (compression > 0)"
            ),
        },
        coords={
            "time": ("time", t, {"units": "s", "long_name": "time since the start of the run"}),
            "x": ("x", x, {"units": "m", "long_name": "along-fault position of the station"}),
        },
        attrs={
            "schema_version": "1",
            "source": "labquake.catalog.synthetic",
            "shear_modulus": float(G),
            "out_of_plane_width": float(W),
            "time_origin": "1970-01-01T00:00:00Z",
        },
    )


def _truth_frame(rows) -> pd.DataFrame:
    cols = [
        "t_start", "t_end", "t_hypo", "x_hypo", "x_min", "x_max", "slip_mean", "slip_max",
        "peak_slip_rate", "moment", "stress_drop", "stress_drop_energy", "energy_radiated",
        "energy_fracture", "energy_dissipated", "rupture_velocity", "truncated", "energy_heat",
        "n_stations", "n_samples", "gap",
    ]  # fmt: skip
    df = pd.DataFrame(rows, columns=cols)
    df = df.astype({"truncated": bool, "gap": bool, "n_stations": np.int64, "n_samples": np.int64})
    df["duration"] = df["t_end"] - df["t_start"]
    df["extent"] = df["x_max"] - df["x_min"]
    df["magnitude"] = moment_magnitude(df["moment"].to_numpy())
    df = df.sort_values(["t_start", "x_min"], kind="stable").reset_index(drop=True)
    df.insert(0, "event_id", np.arange(len(df), dtype=np.int64))
    order = [c.name for c in EVENT_COLUMNS + EXTRA_EVENT_COLUMNS]
    df = df[order + [c for c in df.columns if c not in order]]
    df.attrs["units"] = column_units(df.columns)
    return df
