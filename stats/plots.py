"""Figures of catalogues and run files; each function returns a matplotlib Figure.

Figures are built with :class:`matplotlib.figure.Figure` directly (no pyplot, no display,
no global state), so they can be saved from scripts, tests and servers alike.  Labels are
in display units (µm, MPa, ms) converted at the edge; the data stay in SI.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Rectangle
from matplotlib.ticker import NullFormatter

from .completeness import mc_maxc
from .friction import friction_apparent
from .gutenberg_richter import MIN_EVENTS_B, b_value, fmd
from .omori import OmoriFit, omori_fit
from .profiles import damage_thickness
from .scaling import (
    SCALING_RELATIONS,
    fit_interevent_gamma,
    interevent_density,
    interevent_times,
    scaling_relations,
)

_LABELS = {
    "moment": "moment M0 [N m]",
    "duration": "duration [s]",
    "extent": "extent [m]",
    "stress_drop": "stress drop [Pa]",
}


def plot_frequency_magnitude(magnitudes, delta_m: float, *, mc=None, method="classic") -> Figure:
    """Frequency–magnitude distribution with the Gutenberg–Richter fit above ``mc``.

    Parameters
    ----------
    magnitudes : array_like of shape (n,)
        Magnitudes binned to ``delta_m``.
    delta_m : float
        Bin width.
    mc : float, optional
        Completeness magnitude; default :func:`labquake.stats.mc_maxc`.
    method : str, optional
        b-value estimator (see :func:`labquake.stats.b_value`).

    With fewer than 10 events at or above ``mc`` (the rule of
    :func:`labquake.stats.catalogue_b_value`) no line is drawn and the title says why.
    """
    dist = fmd(magnitudes, delta_m)
    mc = mc_maxc(magnitudes, delta_m) if mc is None else float(mc)
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    ax.semilogy(dist.bins, dist.cumulative, "o", ms=4, label="cumulative N(≥m)")
    shown = dist.counts > 0
    ax.semilogy(dist.bins[shown], dist.counts[shown], "s", ms=3, mfc="none", label="per bin")
    ax.axvline(mc, color="0.4", ls="--", lw=1, label=f"Mc = {mc:.2f}")
    n_above = int(np.sum(np.asarray(magnitudes, float) >= mc - delta_m / 2 - 1e-9))
    est = None
    if n_above < MIN_EVENTS_B:  # (the rule of the catalogue's b-value: no line, the reason)
        ax.set_title(f"no b-value: {n_above} events at or above Mc {mc:.2f}; a b-value needs "
                     f"at least {MIN_EVENTS_B}", fontsize=8)  # fmt: skip
    else:
        try:  # (few events are said in the figure, not warned about)
            est = b_value(magnitudes, mc, delta_m, method, warn_below=0)
        except ValueError as exc:
            ax.set_title(f"no b-value: {exc}"[:80], fontsize=8)
    if est is not None:
        m = dist.bins[dist.bins >= mc - delta_m / 2]
        # (anchored at the observed N(>= mc): est.n counts differences for b-positive)
        above = dist.cumulative[dist.bins >= mc - delta_m / 2]
        n_mc = float(above[0]) if above.size else float(est.n)
        ax.semilogy(m, n_mc * 10 ** (-est.b * (m - mc)), "k-", lw=1.2,
                    label=f"b = {est.b:.2f} ± {est.std:.2f} ({method}, n = {est.n})")  # fmt: skip
        if est.n < MIN_EVENTS_B:  # (b-positive: fewer positive differences than events)
            ax.set_title(f"b from n = {est.n} < {MIN_EVENTS_B} differences: not a reliable "
                         "estimate", fontsize=8)  # fmt: skip
    ax.set_xlabel("magnitude Mw")
    ax.set_ylabel("number of events")
    ax.legend(fontsize=8)
    return fig


def plot_omori(
    times, t_start: float, t_end: float, *, fit: OmoriFit | None = None, bins=25,
    n_families: int | None = None, since: str = "mainshock",
):  # fmt: skip
    """Event rate after the mainshock on logarithmic bins, with the Omori–Utsu fit.

    Parameters
    ----------
    times : array_like of shape (n,)
        Times [s] from the mainshock (e.g. :func:`labquake.stats.sequence_times`).
    t_start, t_end : float
        Window [s], ``t_start > 0`` for the logarithmic axis (0 is replaced by the first
        event time).
    fit : OmoriFit, optional
        Default: :func:`labquake.stats.omori_fit` on the window.
    n_families : int, optional
        The times are those of this many families stacked: the title says so and K (the
        productivity of the stack, the sum of the families') is labelled as such.
    since : str, optional
        What time zero is, for the axis label ("mainshock", "each family's first event's
        end", ...).
    """
    t = np.asarray(times, dtype=np.float64)
    t = t[(t >= t_start) & (t <= t_end)]
    if fit is None:
        fit = omori_fit(t, t_start, t_end)
    lo = t_start if t_start > 0 else t[t > 0].min()
    edges = np.geomspace(lo, t_end, int(bins) + 1)
    counts, _ = np.histogram(t, edges)
    centres, widths = np.sqrt(edges[1:] * edges[:-1]), np.diff(edges)
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    shown = counts > 0
    rate, err = counts[shown] / widths[shown], np.sqrt(counts[shown]) / widths[shown]
    ax.errorbar(centres[shown], rate, yerr=err, fmt="o", ms=4, label="observed")
    if fit.converged:
        tt = np.geomspace(lo, t_end, 200)
        # K/(t + c)^p is a rate in 1/s, so K is in s^(p-1)
        k_unit = rf"s$^{{{fit.p - 1:.2f}}}$"
        stack = "" if n_families is None else f" (sum of {n_families} families)"
        ax.plot(tt, fit.rate(tt), "k-",
                label=f"K={fit.K:.3g} {k_unit}{stack}, c={fit.c:.2g} s, "
                      f"p={fit.p:.2f}±{fit.p_err:.2f}")  # fmt: skip
    else:  # no curve, no numbers: a point that is not a maximum says nothing
        ax.text(0.5, 0.5, "Omori–Utsu fit did not converge:\n" + _wrap(fit.reason),
                transform=ax.transAxes, ha="center", va="center", fontsize=8,
                color="C3")  # fmt: skip
    if n_families is not None:
        ax.set_title(f"{n_families} families stacked, {fit.n} events in "
                     f"[{t_start:.3g}, {t_end:.3g}] s", fontsize=9)  # fmt: skip
    elif not fit.converged:
        ax.set_title(f"{fit.n} events in [{t_start:.3g}, {t_end:.3g}] s: fit did not "
                     "converge", fontsize=9)  # fmt: skip
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel(f"time since {since} [s]")
    ax.set_ylabel("rate [1/s]" if n_families is None else "rate of the stack [1/s]")
    ax.legend(fontsize=8)
    return fig


def _wrap(text: str, width: int = 60) -> str:
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def plot_scaling(events, *, exclude_truncated: bool = True) -> Figure:
    """Moment against duration and extent, stress drop against moment, with power-law fits.

    Raises
    ------
    ValueError
        No relation has events enough for a fit (an empty catalogue, or every event
        truncated): the figure would be empty axes.
    """
    fits = scaling_relations(events, exclude_truncated=exclude_truncated)
    rows = events
    if exclude_truncated and "truncated" in events.columns:
        rows = events[~events["truncated"].to_numpy(bool)]
    if not fits:
        left = f", {len(rows)} not truncated" if len(rows) != len(events) else ""
        raise ValueError(
            f"no scaling relation to draw: the catalogue has {len(events)} events{left}; "
            "a power-law fit needs at least 3 with finite positive values"
        )
    fig = Figure(figsize=(12, 4), layout="constrained")
    for ax, (name, (xc, yc)) in zip(fig.subplots(1, 3), SCALING_RELATIONS.items(), strict=True):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(_LABELS[xc])
        ax.set_ylabel(_LABELS[yc])
        if name not in fits:
            ax.set_title("not enough events", fontsize=9)
            continue
        x, y = rows[xc].to_numpy(float), rows[yc].to_numpy(float)
        ok = np.isfinite(x) & np.isfinite(y) & (x > 0) & (y > 0)
        ax.plot(x[ok], y[ok], ".", ms=4, alpha=0.7)
        fit = fits[name]
        xx = np.geomspace(x[ok].min(), x[ok].max(), 50)
        ax.plot(
            xx, fit.predict(xx), "k-", label=f"exponent {fit.exponent:.2f} ± {fit.exponent_err:.2f}"
        )
        ax.legend(fontsize=8)
        for axis, values in ((ax.xaxis, x[ok]), (ax.yaxis, y[ok])):
            # minor-tick labels collide on short log ranges; a near-constant quantity (a
            # uniform stress drop) gets at least a decade so rounding is not drawn as scatter
            axis.set_minor_formatter(NullFormatter())
            lo, hi = values.min(), values.max()
            if hi < 3 * lo:
                mid = np.sqrt(lo * hi)
                (ax.set_xlim if axis is ax.xaxis else ax.set_ylim)(mid / 3.2, mid * 3.2)
    return fig


def plot_interevent(times, *, bins: int = 20) -> Figure:
    """Density of inter-event times (scaled by their mean) with the gamma fit."""
    dt = interevent_times(times)
    dt = dt[dt > 0]
    centres, density = interevent_density(dt, bins)
    fig = Figure(figsize=(6, 4.5), layout="constrained")
    ax = fig.subplots()
    shown = density > 0
    ax.loglog(centres[shown], density[shown], "o", ms=4, label="observed")
    try:
        g = fit_interevent_gamma(dt)
    except ValueError:
        g = None
    if g is not None:
        from scipy import stats as sps

        u = np.geomspace(centres[0], centres[-1], 200)
        ax.loglog(u, sps.gamma.pdf(u, g.shape, scale=g.scale / g.mean), "k-",
                  label=f"gamma shape {g.shape:.2f} ± {g.shape_err:.2f}")  # fmt: skip
    ax.set_xlabel("Δt / ⟨Δt⟩")
    ax.set_ylabel("probability density")
    ax.legend(fontsize=8)
    return fig


def plot_friction_strain(history, *, theta_deg: float = 60.0) -> Figure:
    """Friction against axial strain (paper Fig. 9): fault friction and apparent friction."""
    if "axial_strain" not in history:
        raise ValueError("history lacks 'axial_strain'")
    strain = np.asarray(history["axial_strain"].values, float)
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    drawn = False
    if "friction_fault" in history:
        ax.plot(100 * strain, history["friction_fault"].values, lw=0.8, label="fault (Eq. 6)")
        drawn = True
    apparent = history["friction_apparent"].values if "friction_apparent" in history else None
    if apparent is None and "sigma1" in history and "sigma3" in history:
        apparent = friction_apparent(history["sigma1"].values, history["sigma3"].values, theta_deg)
    if apparent is not None:
        ax.plot(100 * strain, apparent, lw=0.8, label="apparent (Eqs. 1–3)")
        drawn = True
    if not drawn:
        raise ValueError("history has no friction_fault, friction_apparent or sigma1/sigma3")
    ax.set_xlabel("axial strain [%]")
    ax.set_ylabel("friction [1]")
    ax.legend(fontsize=8)
    return fig


def plot_slip_rate_spacetime(
    ds, events=None, *, floor: float | None = None, max_columns: int = 1500
) -> Figure:
    """Slip rate in the (time, x) plane on a log colour scale, with events and hypocentres.

    Parameters
    ----------
    ds : xarray.Dataset
        Run-file root group (``slip_rate`` on ``(time, x)``).
    events : pandas.DataFrame, optional
        Catalogue: each event is outlined by its ``[t_start, t_end] x [x_min, x_max]``
        box and its hypocentre ``(t_hypo, x_hypo)`` is starred.
    floor : float, optional
        Smallest slip rate shown [m/s]; default 1e-4 of the largest.
    max_columns : int, optional
        Longer records are reduced to this many time columns by block maxima.
    """
    v = np.abs(np.asarray(ds["slip_rate"].transpose("time", "x").values, float))
    t, x = np.asarray(ds["time"].values, float), np.asarray(ds["x"].values, float)
    if t.size > max_columns:
        # Events last a few samples of a long record: keep each block's maximum so that
        # they survive the reduction to screen pixels instead of being resampled away.
        step = -(-t.size // max_columns)
        cut = t.size // step * step
        v = np.nanmax(v[:cut].reshape(-1, step, x.size), axis=1)
        t = t[:cut].reshape(-1, step).mean(axis=1)
    top = np.nanmax(v) if np.isfinite(v).any() else 1.0
    floor = 1e-4 * top if floor is None else floor
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.subplots()
    image = ax.pcolormesh(1e3 * t, 1e3 * x, np.log10(np.maximum(v, floor)).T, shading="auto",
                          cmap="magma", vmin=math.log10(floor), vmax=math.log10(top))  # fmt: skip
    fig.colorbar(image, ax=ax, label="log10 slip rate [m/s]")
    if events is not None and len(events):
        for row in events.itertuples():
            ax.add_patch(Rectangle((1e3 * row.t_start, 1e3 * row.x_min),
                                   1e3 * (row.t_end - row.t_start), 1e3 * (row.x_max - row.x_min),
                                   fill=False, ec="cyan", lw=0.7))  # fmt: skip
        ax.plot(1e3 * events["t_hypo"], 1e3 * events["x_hypo"], "*", color="lime", ms=7,
                mec="k", mew=0.4, label="hypocentres")  # fmt: skip
        ax.legend(fontsize=8, loc="upper right")
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("position along the fault [mm]")
    return fig


def plot_damage_profiles(interface, *, threshold: float = 0.4, shear_stress=None) -> Figure:
    """Damage profile across the interface against time (paper Fig. 15), with T_D.

    Parameters
    ----------
    interface : xarray.Dataset
        The run file's ``interface`` group (``damage_profile`` on ``(snapshot, z)``).
    threshold : float, optional
        Level of the damage thickness drawn as the band edges (±T_D/2).
    shear_stress : (times, values), optional
        A mean shear-stress history [s], [Pa] drawn on a second axis, as in the paper.
    """
    if "damage_profile" not in interface:
        raise ValueError("interface lacks 'damage_profile'")
    prof = interface["damage_profile"].transpose("snapshot", "z").values
    z = interface["z"].values
    t = interface["snapshot_time"].values
    fig = Figure(figsize=(9, 4.5), layout="constrained")
    ax = fig.subplots()
    image = ax.pcolormesh(1e3 * t, 1e6 * z, prof.T, shading="auto", cmap="jet", vmin=0, vmax=1)
    fig.colorbar(image, ax=ax, label="relative damage [1]")
    half = 0.5 * damage_thickness(np.atleast_2d(prof), z, threshold)
    ax.plot(1e3 * t, 1e6 * half, "w--", lw=1, label=f"±T_D/2 (damage > {threshold})")
    ax.plot(1e3 * t, -1e6 * half, "w--", lw=1)
    ax.set_xlabel("time [ms]")
    ax.set_ylabel("position across the interface [µm]")
    ax.legend(fontsize=8, loc="upper left")
    if shear_stress is not None:
        ts, tau = shear_stress
        twin = ax.twinx()
        twin.plot(1e3 * np.asarray(ts), 1e-6 * np.asarray(tau), "k-", lw=0.8)
        twin.set_ylabel("mean shear stress [MPa]")
    return fig


def plot_friction_history(history, events=None, *, theta_deg: float = 60.0) -> Figure:
    """Friction against axial strain and against time, with the catalogue's events marked
    (a tick at each hypocentre time, sized by magnitude); the loading stage only when the
    history says which samples are loading (``stage`` = 1).

    Parameters
    ----------
    history : xarray.Dataset
        The run file's ``history`` group (``time``, ``axial_strain``, ``friction_fault``
        and/or ``friction_apparent`` or ``sigma1``/``sigma3``).
    events : pandas.DataFrame, optional
        Catalogue with ``t_hypo`` [s] (and ``magnitude``).
    """
    for name in ("time", "axial_strain"):
        if name not in history:
            raise ValueError(f"history lacks {name!r}")
    t = np.asarray(history["time"].values, float)
    strain = np.asarray(history["axial_strain"].values, float)
    curves = []
    if "friction_fault" in history:
        curves.append(("fault (Eq. 6)", np.asarray(history["friction_fault"].values, float)))
    if "friction_apparent" in history:
        curves.append(("apparent (Eqs. 1–3)", np.asarray(history["friction_apparent"].values,
                                                          float)))  # fmt: skip
    elif "sigma1" in history and "sigma3" in history:
        curves.append(("apparent (Eqs. 1–3)", friction_apparent(
            history["sigma1"].values, history["sigma3"].values, theta_deg)))  # fmt: skip
    if not curves:
        raise ValueError("history has no friction_fault, friction_apparent or sigma1/sigma3")
    keep = np.ones(t.size, bool)
    if "stage" in history:
        keep = np.asarray(history["stage"].values) >= 1
        if not keep.any():
            keep[:] = True
    fig = Figure(figsize=(10, 4.5), layout="constrained")
    ax_e, ax_t = fig.subplots(1, 2)
    for label, mu in curves:  # the isotropic stage's friction is noise over σ_nn ≈ σ3
        ax_e.plot(100 * strain[keep], mu[keep], lw=0.8, label=label)
        ax_t.plot(1e6 * t[keep], mu[keep], lw=0.8, label=label)
    if events is not None and len(events):
        th = np.asarray(events["t_hypo"], float)
        mag = np.asarray(events["magnitude"], float) if "magnitude" in events else np.zeros(th.size)
        size = 8.0 + 30.0 * (mag - np.nanmin(mag)) / max(np.nanmax(mag) - np.nanmin(mag), 1e-9)
        mu0 = np.interp(th, t, curves[0][1])
        ax_t.scatter(1e6 * th, mu0, s=size, c="k", marker="v", zorder=3,
                     label=f"events ({th.size})")  # fmt: skip
        ax_e.scatter(100 * np.interp(th, t, strain), mu0, s=size, c="k", marker="v", zorder=3)
    ax_e.set_xlabel("axial strain ε1 [%]")
    ax_e.set_ylabel("friction [1]")
    ax_t.set_xlabel("time [µs]")
    ax_t.set_ylabel("friction [1]")
    ax_t.legend(fontsize=8, loc="lower right")
    return fig


def plot_damage_map(grains, snapshots=(0, -1), *, cmap: str = "jet") -> Figure:
    """The grains drawn as their polygons, coloured by relative damage, at some snapshots.

    Parameters
    ----------
    grains : xarray.Dataset
        The run file's ``grains`` group with polygons (``vertex_offset``, ``vertex_x``,
        ``vertex_y`` on ``(snapshot, vertex)``, ``damage`` on ``(snapshot, grain)``).
    snapshots : sequence of int
        Snapshot indices (negative from the end), one panel each.
    """
    from matplotlib.collections import PolyCollection

    for name in ("vertex_offset", "vertex_x", "vertex_y", "damage", "snapshot_time"):
        if name not in grains:
            raise ValueError(f"grains group lacks {name!r} (a run file without polygons)")
    ptr = np.asarray(grains["vertex_offset"].values, np.int64)
    n_snap = grains.sizes["snapshot"]
    idx = [s % n_snap for s in snapshots]
    fig = Figure(figsize=(4.2 * len(idx) + 1.0, 5.0), layout="constrained")
    axes = np.atleast_1d(fig.subplots(1, len(idx), sharex=True, sharey=True))
    image = None
    for ax, s in zip(axes, idx, strict=True):
        vx = 1e3 * np.asarray(grains["vertex_x"].isel(snapshot=s).values, float)
        vy = 1e3 * np.asarray(grains["vertex_y"].isel(snapshot=s).values, float)
        polys = [np.stack([vx[a:b], vy[a:b]], axis=1) for a, b in itertools.pairwise(ptr)]
        image = PolyCollection(polys, array=np.asarray(grains["damage"].isel(snapshot=s).values),
                               cmap=cmap, edgecolors="k", linewidths=0.1)  # fmt: skip
        image.set_clim(0.0, 1.0)
        ax.add_collection(image)
        ax.autoscale_view()
        ax.set_aspect("equal")
        t = float(grains["snapshot_time"].values[s])
        ax.set_title(f"t = {1e6 * t:.1f} µs", fontsize=9)
        ax.set_xlabel("x [mm]")
    axes[0].set_ylabel("y [mm]")
    fig.colorbar(image, ax=list(axes), label="relative damage [1]", shrink=0.8)
    return fig


def _mark_events(ax, events, scale=1e6):
    """A thin vertical line at each event's hypocentre time (``scale`` converts seconds)."""
    if events is None or not len(events) or "t_hypo" not in events:
        return
    th = scale * np.asarray(events["t_hypo"], float)
    for k, t in enumerate(th):
        ax.axvline(t, color="0.55", lw=0.5, zorder=0,
                   label=f"events ({th.size})" if k == 0 else None)  # fmt: skip


def plot_stress_history(history, events=None) -> Figure:
    """Axial stress σ1 and confining stress σ3 against time (paper Fig. 12D), events marked.

    Parameters
    ----------
    history : xarray.Dataset
        The run file's ``history`` group (``time``, ``sigma1`` and optionally ``sigma3``,
        ``axial_strain``).
    events : pandas.DataFrame, optional
        Catalogue with ``t_hypo`` [s]: a thin line at each hypocentre time.
    """
    for name in ("time", "sigma1"):
        if name not in history:
            raise ValueError(f"history lacks {name!r}")
    t = 1e6 * np.asarray(history["time"].values, float)
    fig = Figure(figsize=(10, 4.5), layout="constrained")
    ax_t, ax_e = fig.subplots(1, 2)
    ax_t.plot(t, 1e-6 * np.asarray(history["sigma1"].values, float), lw=0.9, label="σ1")
    if "sigma3" in history:
        ax_t.plot(t, 1e-6 * np.asarray(history["sigma3"].values, float), lw=0.9, label="σ3")
    _mark_events(ax_t, events)
    ax_t.set_xlabel("time [µs]")
    ax_t.set_ylabel("stress [MPa]")
    ax_t.legend(fontsize=8, loc="lower right")
    if "axial_strain" in history:
        ax_e.plot(100 * np.asarray(history["axial_strain"].values, float),
                  1e-6 * np.asarray(history["sigma1"].values, float), lw=0.9)  # fmt: skip
        ax_e.set_xlabel("axial strain ε1 [%]")
        ax_e.set_ylabel("σ1 [MPa]")
    else:
        ax_e.set_axis_off()
    return fig


def plot_thickness_growth(series, damage_fit=None, shear_fit=None) -> Figure:
    """Damage thickness T_D against axial strain and shear thickness T_S against mean slip,
    with the mature-stage growth fits (paper Fig. 17C–F, Eqs. 7 and 9).

    Parameters
    ----------
    series : pandas.DataFrame
        :func:`labquake.stats.thickness_series` (``axial_strain``, ``mean_slip``,
        ``damage_thickness``, ``shear_thickness``).
    damage_fit, shear_fit : GrowthFit, optional
        :func:`labquake.stats.damage_rate` and :func:`labquake.stats.shear_thickness_rate`
        on the same series; drawn over their fitted ranges.
    """
    fig = Figure(figsize=(10, 4.5), layout="constrained")
    ax_d, ax_s = fig.subplots(1, 2)
    for ax, x_col, y_col, fit, x_scale, x_label, y_label, rate in (
        (ax_d, "axial_strain", "damage_thickness", damage_fit, 100.0, "axial strain ε1 [%]",
         "damage thickness T_D [µm]", "dT_D/dε1 = {:.3g} µm/µstrain"),
        (ax_s, "mean_slip", "shear_thickness", shear_fit, 1e6, "mean slip U [µm]",
         "shear thickness T_S [µm]", "dT_S/dU = {:.3g}"),
    ):  # fmt: skip
        ax.set_xlabel(x_label)
        ax.set_ylabel(y_label)
        if x_col not in series or y_col not in series:
            ax.set_title(f"no {y_col.replace('_', ' ')}", fontsize=9)
            continue
        x, y = series[x_col].to_numpy(float), series[y_col].to_numpy(float)
        ax.plot(x_scale * x, 1e6 * y, "o-", ms=3, lw=0.8, label="snapshots")
        if fit is not None:
            xx = np.array([fit.x_start, fit.x_end])
            ax.plot(x_scale * xx, 1e6 * (fit.intercept + fit.rate * xx), "k-", lw=1.5,
                    label="mature stage: " + rate.format(fit.rate))  # fmt: skip
        ax.legend(fontsize=8, loc="upper left")
    return fig


_ROLE_STYLE = {
    "mainshock": ("*", "tab:red", 1.6),
    "foreshock": ("^", "tab:blue", 1.0),
    "aftershock": ("o", "tab:orange", 1.0),
    "isolated": ("o", "0.6", 0.7),
}


def plot_family_timelines(events, *, max_families: int = 40) -> Figure:
    """Family timelines of a clustered catalogue: magnitude against time (top) and each
    family on its own line (bottom), members by role (mainshock, foreshocks, aftershocks,
    isolated), sized by magnitude, each linked to its parent.

    Families are ordered by their first event; isolated events share the bottom line.

    Parameters
    ----------
    events : pandas.DataFrame
        Catalogue after :func:`labquake.catalog.cluster_events` (``t_hypo``, ``magnitude``,
        ``family_id``, ``role``; ``parent_id`` and ``event_id`` for the links).
    max_families : int, optional
        The largest families shown (by member count); the title says how many are left out.
    """
    import pandas as pd

    for name in ("t_hypo", "family_id", "role"):
        if name not in events:
            raise ValueError(f"the catalogue lacks {name!r} (not clustered?)")
    if not len(events):
        raise ValueError("the catalogue has no events")
    t = 1e6 * events["t_hypo"].to_numpy(float)
    mag = events["magnitude"].to_numpy(float) if "magnitude" in events else np.zeros(t.size)
    lo, hi = np.nanmin(mag), np.nanmax(mag)
    size = 12.0 + 60.0 * (mag - lo) / max(hi - lo, 1e-9)
    roles = events["role"].astype(str).to_numpy()
    fam = events["family_id"].to_numpy()
    grouped = roles != "isolated"
    counts = pd.Series(fam[grouped]).value_counts() if grouped.any() else pd.Series(dtype=int)
    kept = set(counts.index[:max_families])
    first = {f: t[(fam == f) & grouped].min() for f in kept}
    order = sorted(kept, key=lambda f: first[f])
    row = {f: i + 1 for i, f in enumerate(order)}
    y = np.array([row.get(f, 0) if g else 0 for f, g in zip(fam, grouped, strict=True)], float)
    shown = (y > 0) | ~grouped
    fig = Figure(figsize=(10, 3.5 + max(2.0, 0.22 * (len(order) + 1))), layout="constrained")
    ax_m, ax = fig.subplots(2, 1, sharex=True,
                            height_ratios=[3.0, max(2.0, 0.22 * (len(order) + 1))])  # fmt: skip
    for f in order:
        member = (fam == f) & grouped
        ax.plot([t[member].min(), t[member].max()], [row[f], row[f]], "-", color="0.75", lw=1)
    if {"parent_id", "event_id"} <= set(events.columns):
        where = {int(e): i for i, e in enumerate(events["event_id"].to_numpy())}
        for i, p in enumerate(events["parent_id"].to_numpy()):
            j = where.get(int(p)) if p >= 0 else None
            if j is None:
                continue
            ax_m.plot([t[j], t[i]], [mag[j], mag[i]], "-", color="0.6", lw=0.6, zorder=1)
            if shown[i] and shown[j] and y[i] > 0:
                ax.annotate("", (t[i], y[i]), (t[j], y[j]),
                            arrowprops={"arrowstyle": "->", "color": "0.4", "lw": 0.6})  # fmt: skip
    ax_m.vlines(t, np.nanmin(mag) - 0.2, mag, colors="0.85", lw=0.6, zorder=0)
    for role, (marker, colour, grow) in _ROLE_STYLE.items():
        sel = roles == role
        if sel.any():
            style = {"marker": marker, "c": colour, "edgecolors": "k", "linewidths": 0.3,
                     "zorder": 3}  # fmt: skip
            ax_m.scatter(t[sel], mag[sel], s=grow * size[sel], label=f"{role} ({int(sel.sum())})",
                         **style)  # fmt: skip
            sel &= shown
            ax.scatter(t[sel], y[sel], s=grow * size[sel], **style)
    ax_m.set_ylabel("magnitude Mw")
    ax_m.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    left_out = int(counts.size - len(order))
    ax_m.set_title(f"{counts.size} families"
                   + (f" ({left_out} smaller ones not drawn below)" if left_out else "")
                   + f", {int((~grouped).sum())} isolated events; lines link each event to "
                   "its parent", fontsize=9)  # fmt: skip
    ax.set_yticks(range(len(order) + 1), ["isolated", *[str(f) for f in order]], fontsize=7)
    ax.set_ylim(-0.7, len(order) + 0.7)
    ax.set_xlabel("time [µs]")
    ax.set_ylabel("family (by first event)")
    return fig


_TREND_PANELS = (
    ("first_peak", "first friction peak (Eq. 6) [1]", 1.0, "Fig. 10D"),
    ("stick_slip", "stick-slip friction, 10–90 % [1]", 1.0, "Fig. 10C"),
    ("damage_thickness", "final damage thickness T_D [µm]", 1e6, "Fig. 17C"),
    ("damage_rate", "dT_D/dε1 [µm/µstrain]", 1.0, "Fig. 17E"),
    ("shear_thickness", "final shear thickness T_S [µm]", 1e6, "Fig. 17D"),
    ("shear_rate", "dT_S/dU [1]", 1.0, "Fig. 17F"),
)


def plot_sigma3_trends(runs, *, paper=None) -> Figure:
    """The runs' friction and interface measures against σ3, side by side (paper Figs. 10C–D
    and 17C–F).

    Parameters
    ----------
    runs : pandas.DataFrame
        One row per run: ``sigma3`` [Pa], ``group`` (a label, e.g. the sample size: one
        line per group), and any of ``first_peak``, ``stick_slip_low``, ``stick_slip_high``,
        ``damage_thickness`` [m], ``damage_rate`` [m per unit strain], ``shear_thickness``
        [m], ``shear_rate`` [1]; NaN where a run lacks the measure.
    paper : dict, optional
        Panel name -> (low, high) of the paper's values in the panel's display units,
        shaded as a band.
    """
    import pandas as pd

    if "sigma3" not in runs:
        raise ValueError("the runs lack 'sigma3'")
    paper = paper or {}
    frame = runs.copy()
    if "stick_slip_low" in frame and "stick_slip_high" in frame:
        frame["stick_slip"] = 0.5 * (frame["stick_slip_low"] + frame["stick_slip_high"])
    groups = frame["group"].astype(str) if "group" in frame else pd.Series(["runs"] * len(frame))
    fig = Figure(figsize=(13, 7.5), layout="constrained")
    axes = fig.subplots(2, 3).ravel()
    for ax, (name, label, scale, source) in zip(axes, _TREND_PANELS, strict=True):
        ax.set_xlabel("σ3 [MPa]")
        ax.set_ylabel(label)
        ax.set_title(f"paper {source}", fontsize=8, loc="right")
        if name in paper and paper[name] is not None:
            lo, hi = paper[name]
            if hi > lo:
                ax.axhspan(lo, hi, color="0.85", zorder=0, label="paper")
            else:
                ax.axhline(lo, color="0.5", ls="--", lw=1, zorder=0, label="paper")
        if name not in frame:
            ax.text(0.5, 0.5, "not available", ha="center", transform=ax.transAxes)
            continue
        for group in dict.fromkeys(groups):
            sel = (groups == group).to_numpy()
            part = frame[sel].sort_values("sigma3")
            s3 = 1e-6 * part["sigma3"].to_numpy(float)
            val = scale * part[name].to_numpy(float)
            line = ax.plot(s3, val, "o-", ms=5, label=group)[0]
            if name == "stick_slip":
                lo = part["stick_slip_low"].to_numpy(float)
                hi = part["stick_slip_high"].to_numpy(float)
                ax.errorbar(s3, val, yerr=[val - lo, hi - val], fmt="none",
                            ecolor=line.get_color(), capsize=3)  # fmt: skip
        ax.legend(fontsize=7)
    return fig


def _axial(history):
    """The axial stage of a triaxial ``history`` (every row where it has no ``stage``)."""
    for name in ("sigma1", "sigma3", "axial_strain"):
        if name not in history:
            raise ValueError(f"history lacks {name!r} (not a triaxial run's history)")
    if "stage" not in history:
        return history
    rows = np.flatnonzero(np.asarray(history["stage"].values) == 1)
    if rows.size == 0:
        raise ValueError("history has no row of the axial stage (stage == 1)")
    return history.isel(time=rows)


def plot_triaxial_curves(histories, labels=None, *, peaks=None, paper_strains=None) -> Figure:
    """Triaxial curves against axial strain (paper Fig. 2): σ1 − σ3, the volumetric strain
    and the share of bonds broken, one line per run, the peaks marked.

    Parameters
    ----------
    histories : xarray.Dataset or sequence of them
        The runs' ``history`` groups (``sigma1``, ``sigma3``, ``axial_strain``;
        ``volumetric_strain``, ``broken_fraction`` and ``stage`` where they have them); the
        axial stage's rows are drawn.
    labels : sequence of str, optional
        A legend entry per run (default σ3).
    peaks : sequence of PeakStrength or None, optional
        Each run's :func:`~labquake.stats.peak_strength`: a filled dot where reached, an
        open one where only a lower bound.
    paper_strains : sequence of (float or None), optional
        The paper's axial strain at failure for each run [1], a dotted line in its colour.
    """
    if hasattr(histories, "data_vars"):
        histories = [histories]
    histories = list(histories)
    n = len(histories)
    peaks = list(peaks) if peaks is not None else [None] * n
    paper_strains = list(paper_strains) if paper_strains is not None else [None] * n
    if len(peaks) != n or len(paper_strains) != n or (labels is not None and len(labels) != n):
        raise ValueError(f"{n} histories: expected as many labels, peaks and paper strains")
    fig = Figure(figsize=(13, 4.2), layout="constrained")
    ax_q, ax_v, ax_b = fig.subplots(1, 3)
    for i, h in enumerate(histories):
        ax = _axial(h)
        e1 = 100 * np.asarray(ax["axial_strain"].values, float)
        q = 1e-6 * (np.asarray(ax["sigma1"].values, float) - np.asarray(ax["sigma3"].values, float))
        s3 = 1e-6 * float(np.nanmedian(np.asarray(ax["sigma3"].values, float)))
        label = labels[i] if labels is not None else f"σ3 = {s3:g} MPa"
        colour = f"C{i % 10}"
        ax_q.plot(e1, q, lw=1.0, color=colour, label=label)
        peak = peaks[i]
        if peak is not None:
            ax_q.plot(100 * peak.axial_strain, 1e-6 * peak.differential_stress, "o",
                      color=colour, mfc=colour if peak.reached else "none", ms=6)  # fmt: skip
        strain = paper_strains[i]
        if strain is not None and math.isfinite(strain):
            ax_q.axvline(100 * strain, color=colour, ls=":", lw=1.0)
        if "volumetric_strain" in ax:
            ax_v.plot(e1, 100 * np.asarray(ax["volumetric_strain"].values, float), lw=1.0,
                      color=colour)  # fmt: skip
        if "broken_fraction" in ax:
            ax_b.plot(e1, 100 * np.asarray(ax["broken_fraction"].values, float), lw=1.0,
                      color=colour)  # fmt: skip
    ax_q.set(xlabel="axial strain ε1 [%]", ylabel="σ1 − σ3 [MPa]")
    ax_q.set_title("peak: filled reached, open lower bound; dotted: paper's failure",
                   fontsize=8)  # fmt: skip
    ax_q.legend(fontsize=8)
    ax_v.axhline(0.0, color="0.6", lw=0.6)
    ax_v.set(xlabel="axial strain ε1 [%]", ylabel="volumetric strain ε_V [%] (dilatancy > 0)")
    ax_b.set(xlabel="axial strain ε1 [%]", ylabel="bonds broken [%]")
    return fig


def plot_strength_envelope(sigma3, sigma1, reached=None, fit=None) -> Figure:
    """Peak strengths and their Mohr–Coulomb envelope: σ1 against σ3 at the peaks with the
    fitted line (left), and the peaks' Mohr circles under τ = c + σ_n tan φ (right).

    Parameters
    ----------
    sigma3, sigma1 : array_like
        Confining and axial stress at each peak [Pa].
    reached : array_like of bool, optional
        Which peaks were reached (filled); the others are lower bounds (open), left out of
        the fit by :func:`~labquake.stats.mohr_coulomb_fit` callers.
    fit : MohrCoulomb, optional
        The envelope (:func:`~labquake.stats.mohr_coulomb_fit`) to draw.
    """
    s3 = 1e-6 * np.asarray(sigma3, float)
    s1 = 1e-6 * np.asarray(sigma1, float)
    if s3.shape != s1.shape or s3.ndim != 1 or s3.size == 0:
        raise ValueError(f"sigma3 and sigma1 must be 1-D pairs; got {s3.shape} and {s1.shape}")
    ok = np.ones(s3.size, bool) if reached is None else np.asarray(reached, bool)
    fig = Figure(figsize=(11, 4.5), layout="constrained")
    ax_p, ax_m = fig.subplots(1, 2)
    ax_p.plot(s3[ok], s1[ok], "o", color="C0", label="peak")
    if (~ok).any():
        ax_p.plot(s3[~ok], s1[~ok], "o", mfc="none", color="C0", label="lower bound (no peak)")
    top = max(float(s3.max()), 1.0) * 1.1
    if fit is not None:
        x = np.linspace(0.0, top, 50)
        ax_p.plot(x, 1e-6 * fit.ucs + fit.slope * x, "-", color="C3", lw=1.0,
                  label=f"σ1 = {1e-6 * fit.ucs:.0f} MPa + {fit.slope:.2f} σ3")  # fmt: skip
    ax_p.set(xlabel="σ3 [MPa]", ylabel="σ1 at the peak [MPa]", xlim=(0, top))
    ax_p.legend(fontsize=8)
    angle = np.linspace(0.0, np.pi, 120)
    for a, b, filled in zip(s3, s1, ok, strict=True):
        centre, radius = 0.5 * (a + b), 0.5 * (b - a)
        ax_m.plot(centre + radius * np.cos(angle), radius * np.sin(angle), lw=1.0,
                  color="C0", ls="-" if filled else "--")  # fmt: skip
    if fit is not None:
        x = np.linspace(0.0, float(s1.max()), 50)
        ax_m.plot(x, 1e-6 * fit.cohesion + fit.friction_coefficient * x, color="C3", lw=1.0,
                  label=f"φ = {fit.friction_angle_deg:.1f}°, c = {1e-6 * fit.cohesion:.0f} MPa")
        ax_m.legend(fontsize=8)
    ax_m.set(xlabel="normal stress σ_n [MPa]", ylabel="shear stress τ [MPa]", aspect="equal")
    ax_m.set_ylim(bottom=0.0)
    return fig
