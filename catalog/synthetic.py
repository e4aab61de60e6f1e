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
radiates nothing in this energy budget).  With a loading rate :math:`\\dot\\tau`
(``stress_rate``, the interseismic reloading) the stress also rises by
:math:`\\dot\\tau` per second everywhere from the record's first sample, so a station's drop is
:math:`\\Delta\\tau - \\dot\\tau T(x)` and the energies are those of the stress, still
linear in time over the slip (:math:`E_R = 0` still).

Samples hold the *cell average* of the slip rate over the sample's tributary interval, so the
tributary-weighted sums of :func:`~labquake.catalog.detect_events` recover slip exactly except
for the partial cells at the onset and arrest of slip.  The fault integrals of the truth use
the same station tributary lengths as the detector (``docs/physics.md``, "Events").
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
import pandas as pd
import xarray as xr

from labquake.data_schema import EVENT_COLUMNS, EXTRA_EVENT_COLUMNS, column_units, time_weights

from .detect import moment_magnitude

SHEAR_MODULUS = 27.1e9  # marble (docs/physics.md) [Pa]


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


def fault_grid(
    n_stations=200, length=6e-3, n_samples=2000, dt=1e-7, *, jitter_x=0.0, jitter_t=0.0, seed=None
):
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
    stress_rate=0.0,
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
        Shear stress before any event [Pa], at ``t[0]``.
    stress_rate : float or ndarray of shape (n_x,)
        Loading rate of the shear stress [Pa/s], between events and during them (the
        interseismic reloading: without it a long sequence drains the stress, below zero
        once enough events overlap).  The truth's stress drops and energies are those of
        the loaded stress (see the module notes).
    normal_stress : float or None
        Uniform normal stress written as ``normal_stress`` [Pa]; None leaves it out.
    creep_rate : float
        Background slip rate added everywhere [m/s] (keep it below the detection threshold).
    noise : float or ndarray of shape (n_t, n_x)
        Standard deviation of additive white Gaussian noise on the slip rate [m/s], or a
        noise field added as it is (e.g. ``labquake.catalog.noise.surrogate_noise``, or
        a measured record's own fluctuations).
    nan_fraction : float
        Fraction of samples set to NaN, in runs of ``nan_run`` samples at a station.
    dtype : numpy dtype
        dtype of the written fields (float32 is accepted by the schema).
    """
    rng = np.random.default_rng(seed)
    x = np.asarray(x, np.float64)
    t = np.asarray(t, np.float64)
    nt, nx = t.size, x.size
    field = None
    if np.ndim(noise) == 2:
        field = np.asarray(noise, np.float64)
        if field.shape != (nt, nx):
            raise ValueError(f"noise field has shape {field.shape}; expected (n_t, n_x) = "
                             f"{(nt, nx)}")  # fmt: skip
        noise = 0.0
    elif np.ndim(noise) != 0 or not (np.isfinite(noise) and noise >= 0):
        raise ValueError(f"noise is {noise!r}; expected a standard deviation >= 0 [m/s] or a "
                         "(n_t, n_x) field")  # fmt: skip
    lo, hi = _cells(t)
    width = hi - lo
    wx = time_weights(x)
    dtype = np.dtype(dtype)
    v = np.full((nt, nx), float(creep_rate), dtype=dtype)
    tau = np.broadcast_to(np.asarray(tau_initial, np.float64), (nx,)).copy()
    # stress increments between samples; integrated once at the end (in float64)
    weakening = np.zeros((nt, nx), dtype=dtype)
    rate_x = np.asarray(stress_rate, np.float64)
    if rate_x.ndim > 1 or (rate_x.ndim == 1 and rate_x.size != nx) or not np.isfinite(rate_x).all():
        raise ValueError(f"stress_rate is {stress_rate!r}; expected a finite rate [Pa/s], or "
                         f"one per station ({nx})")  # fmt: skip
    rate_x = np.broadcast_to(rate_x, (nx,))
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
        # stress: linear weakening with slip, i.e. with time for a constant slip rate; the
        # drop f(t) = Δτ clip((t - t_a)/T, 0, 1) enters as increments f(t_i) - f(t_{i-1}),
        # non-zero only from row i0 to the first row where it is complete
        r0, r1 = max(i0 - 1, 0), min(i1 + 1, nt)
        f = rup.stress_drop * np.clip((t[r0:r1, None] - ta) / T, 0.0, 1.0)
        weakening[r0 + 1 : r1, cols] += np.diff(f, axis=0)
        if r0 == 0:
            weakening[0, cols] += f[0]
        # truth (continuous model, visible part of the record)
        ta_v = np.maximum(ta, t[0])
        tb_v = np.minimum(tb, t[-1])
        D = rup.slip_rate * np.clip(tb_v - ta_v, 0.0, None)
        w = wx[cols]
        dtau = rup.stress_drop
        # the stress at a station is linear in time over its slip (loading minus linear
        # weakening): from tau0 at the front's arrival to tau1 at healing, through tau_a
        # and tau_b at the ends of the visible part, the slip rate constant between
        rate = rate_x[cols]
        slope = rate - dtau / T
        tau0 = tau[cols] + rate * (ta - t[0])
        tau1 = tau0 + slope * T
        tau_a = tau0 + slope * (ta_v - ta)
        tau_b = tau0 + slope * (np.maximum(tb_v, ta_v) - ta)
        tau_min = np.minimum(tau_a, tau_b)
        drop = tau0 - tau1
        potency = np.sum(D * w)
        truncated = bool(ta.min() < t[0] or tb.max() > t[-1]) or cols[0] == 0 or cols[-1] == nx - 1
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
                "stress_drop": np.sum(drop * w) / w.sum(),
                "stress_drop_energy": np.sum(drop * D * w) / potency if potency > 0 else np.nan,
                # (the stress is linear in time over the slip: nothing radiated, and the
                # detector's stress before and after a cut span is the cut's, tau_a, tau_b)
                "energy_radiated": 0.0,
                "energy_fracture": W * np.sum((0.5 * (tau_a + tau_b) - tau_min) * D * w),
                "energy_dissipated": W * np.sum(0.5 * (tau_a + tau_b) * D * w),
                "rupture_velocity": rup.v_r,
                "truncated": truncated,
                "energy_heat": W * np.sum(tau_min * D * w),
                "n_stations": int(cols.size),
                "n_samples": int(np.count_nonzero(frac > 0)),
                "gap": False,
                "rupture_velocity_unresolved": False,
                "rupture_velocity_min": rup.v_r,  # (the truth: exact)
                "rupture_velocity_max": rup.v_r,
                "truncated_by": ", ".join(
                    name for cut, name in ((ta.min() < t[0], "record start"),
                                           (tb.max() > t[-1], "record end"),
                                           (cols[0] == 0, "first station"),
                                           (cols[-1] == nx - 1, "last station")) if cut
                ) or "none",
            }
        )
        tau[cols] -= dtau
    if rate_x.any():
        weakening[1:] -= np.diff(t)[:, None] * rate_x  # (loading: a negative weakening)
    tau0_all = np.broadcast_to(np.asarray(tau_initial, np.float64), (nx,))
    wt = time_weights(t)[:, None]
    slip = np.empty((nt, nx), dtype=dtype)
    # column blocks keep the float64 temporaries small
    for j in range(0, nx, 16):
        c = slice(j, min(j + 16, nx))
        weakening[:, c] = tau0_all[c] - np.cumsum(weakening[:, c], axis=0, dtype=np.float64)
        if noise > 0:
            v[:, c] += rng.normal(0.0, noise, (nt, c.stop - c.start))
        if field is not None:
            v[:, c] += field[:, c]
        slip[:, c] = np.cumsum(v[:, c] * wt, axis=0, dtype=np.float64)
    tau_field = weakening
    if nan_fraction > 0:
        n_runs = round(nan_fraction * nt * nx / max(nan_run, 1))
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

    fields = {
        "slip_rate": var(v, "m/s", "fault-parallel slip rate (upper minus lower side)"),
        "slip": var(slip, "m", "cumulative fault slip"),
        "shear_stress": var(tau, "Pa", "shear stress sigma_nt on the fault"),
    }
    if sigma_n is not None:
        # uniform: a broadcast view costs no memory
        uniform = np.broadcast_to(np.asarray(sigma_n, dtype), v.shape)
        fields["normal_stress"] = var(
            uniform, "Pa", "normal stress sigma_nn on the fault (compression > 0)"
        )
    return xr.Dataset(
        fields,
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
        "n_stations", "n_samples", "gap", "rupture_velocity_unresolved",
        "rupture_velocity_min", "rupture_velocity_max", "truncated_by",
    ]  # fmt: skip
    df = pd.DataFrame(rows, columns=cols)
    df = df.astype({"truncated": bool, "gap": bool, "n_stations": np.int64, "n_samples": np.int64,
                    "rupture_velocity_unresolved": bool})
    df["duration"] = df["t_end"] - df["t_start"]
    df["extent"] = df["x_max"] - df["x_min"]
    df["magnitude"] = moment_magnitude(df["moment"].to_numpy())
    df = df.sort_values(["t_start", "x_min"], kind="stable").reset_index(drop=True)
    df.insert(0, "event_id", np.arange(len(df), dtype=np.int64))
    order = [c.name for c in EVENT_COLUMNS + EXTRA_EVENT_COLUMNS]
    df = df[order + [c for c in df.columns if c not in order]]
    df.attrs["units"] = column_units(df.columns)
    return df


# ------------------------------------------------------------------------ canned scenarios
def _grid_or_default(grid):
    return fault_grid() if grid is None else grid


def crack(*, bilateral=True, grid=None, **kwargs):
    """One crack-like rupture in the middle of the fault (unilateral if ``bilateral=False``)."""
    x, t = _grid_or_default(grid)
    L = x[-1] - x[0]
    left, right = x[0] + 0.2 * L, x[0] + 0.8 * L
    x0 = 0.5 * (left + right) if bilateral else left
    rup = Rupture(t0=t[0] + 0.2 * (t[-1] - t[0]), x0=x0, x_left=left, x_right=right, **kwargs)
    return render([rup], x, t)


def slip_pulse(*, grid=None, **kwargs):
    """One self-healing slip pulse running from the left third of the fault to the right."""
    kwargs.setdefault("rise_time", 1e-6)
    x, t = _grid_or_default(grid)
    L = x[-1] - x[0]
    rup = Rupture(
        t0=t[0] + 0.1 * (t[-1] - t[0]), x0=x[0] + 0.15 * L, x_left=x[0] + 0.15 * L,
        x_right=x[0] + 0.85 * L, kind="pulse", **kwargs,
    )  # fmt: skip
    return render([rup], x, t)


def simultaneous_pair(*, grid=None, **kwargs):
    """Two ruptures at the same time in separate places of the fault: two events."""
    x, t = _grid_or_default(grid)
    L = x[-1] - x[0]
    t0 = t[0] + 0.3 * (t[-1] - t[0])
    a = Rupture(t0=t0, x0=x[0] + 0.2 * L, x_left=x[0] + 0.1 * L, x_right=x[0] + 0.35 * L, **kwargs)
    b = Rupture(t0=t0, x0=x[0] + 0.7 * L, x_left=x[0] + 0.55 * L, x_right=x[0] + 0.9 * L, **kwargs)
    return render([a, b], x, t)


def edge_events(*, grid=None, **kwargs):
    """Ruptures touching the fault ends and the record start/end (all ``truncated``)."""
    x, t = _grid_or_default(grid)
    L, T = x[-1] - x[0], t[-1] - t[0]
    rups = [
        Rupture(t0=t[0] + 0.2 * T, x0=x[0], x_left=x[0], x_right=x[0] + 0.2 * L, **kwargs),
        Rupture(t0=t[0] + 0.4 * T, x0=x[-1], x_left=x[0] + 0.8 * L, x_right=x[-1], **kwargs),
        # starts before the record: hypocentre time before t[0]
        Rupture(
            t0=t[0] - 2e-6,
            x0=x[0] + 0.5 * L,
            x_left=x[0] + 0.4 * L,
            x_right=x[0] + 0.6 * L,
            **kwargs,
        ),
        Rupture(
            t0=t[-1] - 1e-6,
            x0=x[0] + 0.5 * L,
            x_left=x[0] + 0.45 * L,
            x_right=x[0] + 0.55 * L,
            **kwargs,
        ),
    ]
    return render(rups, x, t)


def gr_sequence(
    n_mainshocks=20,
    *,
    b=1.0,
    m_min=None,
    m_max=None,
    n_stations=200,
    length=6e-3,
    dt=1e-7,
    mainshock_interval=100e-6,
    productivity=2.0,
    alpha=0.8,
    omori_c=2e-6,
    omori_p=1.1,
    aftershock_window=80e-6,
    stress_drop=5e6,
    v_r=3000.0,
    out_of_plane_width=4e-3,
    shear_modulus=SHEAR_MODULUS,
    stress_rate=None,
    tau_initial=None,
    min_stress=10e6,
    seed=None,
    **render_options,
):
    """A sequence whose sizes follow Gutenberg–Richter and whose aftershocks follow Omori.

    Background events arrive as a Poisson process (mean interval ``mainshock_interval``),
    and every magnitude is drawn from one Gutenberg–Richter law of slope ``b`` on
    ``[m_min, m_max]``.  Each background event triggers a Poisson number
    ``productivity·10^(alpha (m - m_min))`` of events whose delays after its end follow the
    Omori–Utsu density :math:`\\propto (t + c)^{-p}` on ``[0, aftershock_window]``, with
    hypocentres within one rupture length of it.  Roles follow docs/physics.md: in each family
    the largest event is the mainshock, earlier members foreshocks, later ones aftershocks
    (so a triggered event larger than its trigger makes the trigger a foreshock).
    A rupture of magnitude m has moment :math:`M_0 = 10^{1.5 m + 9.1}` and extent L from
    the 2-D crack scaling :math:`M_0 = G W \\bar D L` with
    :math:`\\bar D = \\Delta\\tau L / G`; its slip rate is set so that the rendered moment
    equals :math:`M_0` exactly.  Candidates that would touch an earlier rupture in
    space–time (within 3 samples and 2 stations) are redrawn, so every
    rupture is one detectable event.

    The stress is reloaded at ``stress_rate`` [Pa/s] (:func:`render`); by default each
    station at the rate that gives back, over the record, what the sequence's stress drops
    take there, so it ends where it began however long the sequence.  The initial stress
    ``tau_initial`` is by default, station by station, the lowest that keeps the shear
    stress at or above ``min_stress`` [Pa] throughout (a fault slipping forward under a
    negative shear stress would dissipate negative energy).

    Returns
    -------
    ds, truth
        As :func:`render`; ``truth`` has the extra columns ``family`` (index of the
        family) and ``role`` ("mainshock", "foreshock", "aftershock", or "isolated" for a
        background event that triggered nothing).
    """
    rng = np.random.default_rng(seed)
    W, G = out_of_plane_width, shear_modulus
    dx = length / (n_stations - 1)
    mw_of_length = lambda L: moment_magnitude(stress_drop * L * L * W)  # noqa: E731
    if m_min is None:
        m_min = float(mw_of_length(6 * dx))
    if m_max is None:
        m_max = float(mw_of_length(0.8 * length))
    beta = b * np.log(10.0)

    def draw_magnitude(upper):
        u = rng.random()
        span = 1.0 - np.exp(-beta * (upper - m_min))
        return m_min - np.log(1.0 - u * span) / beta

    def draw_omori_delay():
        # inverse CDF of (t + c)^-p on [0, T]
        c, p, T = omori_c, omori_p, aftershock_window
        u = rng.random()
        if abs(p - 1.0) < 1e-12:
            return c * ((T + c) / c) ** u - c
        a, z = c ** (1 - p), (T + c) ** (1 - p)
        return (a + u * (z - a)) ** (1.0 / (1 - p)) - c

    placed: list[tuple[float, float, float, float]] = []
    specs: list[tuple[Rupture, int, str]] = []

    def try_place(t0, m, centre, family, role):
        m0 = 10 ** (1.5 * m + 9.1)
        L = min(np.sqrt(m0 / (stress_drop * W)), 0.95 * length)
        left = np.clip(centre - L / 2, 0.0, length - L)
        right = left + L
        x0 = left + rng.random() * L
        r_max = max(x0 - left, right - x0)
        duration = r_max / v_r + 2.0 * L / v_r  # generous: the rise time is fitted later
        box = (t0 - 3 * dt, t0 + duration + 3 * dt, left - 2 * dx, right + 2 * dx)
        for q in placed:
            if box[0] < q[1] and q[0] < box[1] and box[2] < q[3] and q[2] < box[3]:
                return None
        placed.append(box)
        rup = Rupture(t0=t0, x0=x0, x_left=left, x_right=right, v_r=v_r, slip_rate=1.0,
                      rise_time=2.0 * L / v_r, stress_drop=stress_drop)  # fmt: skip
        specs.append((rup, family, role, m0))
        return rup

    t_now = 10 * dt
    for fam in range(n_mainshocks):
        t_now += rng.exponential(mainshock_interval)
        m = draw_magnitude(m_max)
        ms = None
        for _ in range(50):
            ms = try_place(t_now, m, rng.random() * length, fam, "mainshock")
            if ms is not None:
                break
            t_now += 10 * dt
        if ms is None:
            continue
        t_end = ms.t0 + float(np.max(ms.rise(np.array([ms.x_left, ms.x0, ms.x_right]))))
        n_aft = rng.poisson(productivity * 10 ** (alpha * (m - m_min)))
        for _ in range(n_aft):
            # the same GR law as every event (drawn once: redrawing on rejection would favour
            # small ones); an aftershock larger than its trigger makes that one a foreshock
            ma = draw_magnitude(m_max)
            for _attempt in range(20):
                centre = rng.uniform(
                    ms.x_left - (ms.x_right - ms.x_left), ms.x_right + (ms.x_right - ms.x_left)
                )
                ta = t_end + 3 * dt + draw_omori_delay()
                if try_place(ta, ma, float(np.clip(centre, 0, length)), fam, "aftershock"):
                    break
        t_now = max(t_now, t_end + aftershock_window)

    x, t = fault_grid(n_stations, length, int((t_now + aftershock_window) / dt) + 20, dt)
    wx = time_weights(x)
    ruptures = []
    for rup, _fam, _role, m0 in specs:
        cols = (x >= rup.x_left) & (x <= rup.x_right)
        if not cols.any():  # thinner than a station spacing: widen to the nearest station
            j = int(np.argmin(np.abs(x - rup.x0)))
            rup = replace(rup, x_left=x[j], x_right=x[j], x0=x[j])
            cols = x == x[j]
        # slip rate of a 2-D crack ~ 2 Δτ v_r / G whatever its size: fit the rise time to
        # the target potency, and the rate too when the rise time would be under 2 samples
        potency = m0 / (G * W)
        rate = 2.0 * stress_drop * v_r / G
        front = rup.rise(x[cols]) - rup.rise_time  # time from arrival to crack healing
        t_rise = (potency / rate - np.sum(front * wx[cols])) / np.sum(wx[cols])
        rup = replace(rup, rise_time=max(t_rise, 2 * dt))
        rate = potency / np.sum(rup.rise(x[cols]) * wx[cols])
        ruptures.append(replace(rup, slip_rate=rate))
    stress_rate, tau_initial = _reloading(ruptures, x, t, stress_rate, tau_initial, min_stress)
    ds, truth = render(ruptures, x, t, shear_modulus=G, out_of_plane_width=W, seed=rng,
                       stress_rate=stress_rate, tau_initial=tau_initial,
                       **render_options)  # fmt: skip
    order = np.argsort([r.t0 for r in ruptures], kind="stable")
    # render sorts by t0 then by x_min: recover the spec of each truth row
    keyed = {
        (round(r.t0 / dt, 6), round(r.x_left / dx, 6)): s
        for r, s in zip(ruptures, specs, strict=True)
    }
    fam = []
    for r in truth.itertuples():
        rup_ = next(
            rr
            for rr in (ruptures[i] for i in order)
            if abs(rr.t0 - r.t_hypo) < 1e-15 + 1e-9 * dt and abs(rr.x0 - r.x_hypo) < 1e-12
        )
        s = keyed[(round(rup_.t0 / dt, 6), round(rup_.x_left / dx, 6))]
        fam.append(s[1])
    truth["family"] = np.asarray(fam, np.int64)
    truth["role"] = _roles_by_size(truth["family"].to_numpy(), truth["moment"].to_numpy())
    truth.attrs["units"] = column_units(truth.columns)
    ds.attrs["scene"] = "synthetic-gr-sequence"
    return ds, truth


def _reloading(ruptures, x, t, stress_rate, tau_initial, min_stress):
    """Loading rate and initial stress per station of :func:`gr_sequence` (its notes).

    A station's stress is lowest where one of its drops ends (it falls only while it
    slips, where the weakening outpaces the loading), or at the record's start or end:
    the deficit at an end of a drop is the drops completed so far less the loading since
    the record's start.
    """
    nx = x.size
    cols, ends, drops = [], [], []
    for r in ruptures:
        c = np.flatnonzero((x >= r.x_left) & (x <= r.x_right))
        cols.append(c)
        ends.append(r.arrival(x[c]) + r.rise(x[c]))
        drops.append(np.full(c.size, r.stress_drop))
    cols, ends, drops = (np.concatenate(a) if a else np.zeros(0) for a in (cols, ends, drops))
    cols = cols.astype(np.int64)
    if stress_rate is None:
        stress_rate = np.bincount(cols, drops, nx) / (t[-1] - t[0])
    rate = np.broadcast_to(np.asarray(stress_rate, np.float64), (nx,))
    if tau_initial is None:
        order = np.lexsort((ends, cols))
        cols, ends, drops = cols[order], ends[order], drops[order]
        taken = np.cumsum(drops)  # by station, then in time: restart each station's sum
        first = np.searchsorted(cols, np.arange(nx))
        before = np.concatenate([[0.0], taken])[first]
        deficit = taken - before[cols] - rate[cols] * (ends - t[0])
        # at the record's end: all the drops less all the loading (a negative rate's
        # lowest stress); at its start, none
        worst = np.maximum(np.bincount(cols, drops, nx) - rate * (t[-1] - t[0]), 0.0)
        np.maximum.at(worst, cols, deficit)
        tau_initial = min_stress + worst
    return stress_rate, tau_initial


def _roles_by_size(family, moment):
    """docs/physics.md roles: the largest event of a family is the mainshock, earlier members are
    foreshocks, later ones aftershocks; a family of one is "isolated" (rows in time order)."""
    roles = np.empty(family.size, dtype=object)
    for f in np.unique(family):
        rows = np.flatnonzero(family == f)
        if rows.size == 1:
            roles[rows] = "isolated"
            continue
        main = rows[np.argmax(moment[rows])]
        roles[rows] = np.where(rows < main, "foreshock", "aftershock")
        roles[main] = "mainshock"
    return roles.tolist()


def match_events(
    detected: pd.DataFrame, truth: pd.DataFrame, *, time_tolerance, distance_tolerance
):
    """Pair detected events with true ones by hypocentre proximity (greedy nearest first).

    Two events can pair when ``|Δt_hypo| <= time_tolerance`` and
    ``|Δx_hypo| <= distance_tolerance``; pairs are taken in order of the scaled distance
    ``max(|Δt|/time_tolerance, |Δx|/distance_tolerance)``, each event used once.

    Returns
    -------
    pairs : ndarray of shape (n_pairs, 2)
        ``(truth row, detected row)``.
    recall, precision : float
    """
    from scipy.spatial import cKDTree

    a = np.column_stack([truth["t_hypo"] / time_tolerance, truth["x_hypo"] / distance_tolerance])
    b = np.column_stack(
        [detected["t_hypo"] / time_tolerance, detected["x_hypo"] / distance_tolerance]
    )
    pairs = []
    if len(a) and len(b):
        sdm = cKDTree(a).sparse_distance_matrix(cKDTree(b), 1.0, p=np.inf, output_type="ndarray")
        used_a, used_b = set(), set()
        for i, j, _ in sorted(sdm.tolist(), key=lambda r: r[2]):
            if i not in used_a and j not in used_b:
                used_a.add(i)
                used_b.add(j)
                pairs.append((i, j))
    pairs = np.array(sorted(pairs), dtype=np.int64).reshape(-1, 2)
    recall = len(pairs) / len(truth) if len(truth) else 1.0
    precision = len(pairs) / len(detected) if len(detected) else 1.0
    return pairs, recall, precision
