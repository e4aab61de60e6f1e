r"""The cohesive-zone contact law between grains (docs/physics.md, "The cohesive-zone law").

Physics reference: Mollon, Aubry & Schubnel, Section II and Figure 1D of the seed paper;
the normative pseudo-code is the one of ``docs/physics.md``.

An intact bond is linear up to :math:`P_{lim}` at :math:`\delta_{lim} = P_{lim}/k`, softens on
the secant

.. math::

    k_D = \frac{(1 - D) P_{lim} + D P_{res}}{\delta_{max}},\qquad
    D = \mathrm{clip}\left(\frac{\delta_{max} - \delta_{lim}}{\delta_{res} - \delta_{lim}},
    0, 1\right),

where :math:`\delta_{max}` is the largest past value of
:math:`\max(\max(\delta_n, 0), |\delta_t|)`; a broken bond (:math:`D = 1`) carries at most
:math:`P_{res}` in tension (until :math:`\delta_{loss}`) and in shear.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields

import numpy as np

from ._czm_kernels import czm_path

__all__ = ["CZMParams", "as_czm_params", "czm_response", "czm_response_reference", "czm_work"]


@dataclass(frozen=True)
class CZMParams:
    """Parameters of the cohesive-zone law (SI units, values of the interface as a whole).

    Parameters
    ----------
    k : float
        Contact stiffness [Pa/m].
    p_lim : float
        Ultimate strength P_lim [Pa].
    p_res : float
        Residual strength (cohesion of a broken contact) P_res [Pa].
    delta_res : float
        Gap at full damage δ_res [m]; must exceed δ_lim = p_lim / k.
    delta_loss : float
        Normal gap beyond which a broken contact is lost δ_loss [m]; must be at least
        δ_res.
    gamma : float
        Contact damping ratio (fraction of the critical damping of the contact spring).
    """

    k: float
    p_lim: float
    p_res: float
    delta_res: float
    delta_loss: float
    gamma: float = 0.3

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ValueError(f"CZMParams.{f.name} is {value!r}; expected a number") from None
            if not math.isfinite(value):
                raise ValueError(f"CZMParams.{f.name} is {value!r}; expected a finite number")
            object.__setattr__(self, f.name, value)
        for name in ("k", "p_lim", "delta_loss"):
            if getattr(self, name) <= 0:
                raise ValueError(f"CZMParams.{name} is {getattr(self, name)!r}; expected > 0")
        if not 0 <= self.p_res <= self.p_lim:
            raise ValueError(
                f"CZMParams.p_res is {self.p_res!r}; expected 0 <= p_res <= p_lim={self.p_lim!r}"
            )
        if self.delta_res <= self.delta_lim:
            raise ValueError(
                f"CZMParams.delta_res is {self.delta_res!r}; expected > delta_lim = p_lim/k "
                f"= {self.delta_lim!r}"
            )
        if self.delta_loss < self.delta_res:
            # a broken contact is lost beyond δ_loss, so a bond must be able to break first
            raise ValueError(
                f"CZMParams.delta_loss is {self.delta_loss!r}; expected >= delta_res = "
                f"{self.delta_res!r} (a contact is lost only once broken)"
            )
        if self.gamma < 0:
            raise ValueError(f"CZMParams.gamma is {self.gamma!r}; expected >= 0")

    @property
    def delta_lim(self) -> float:
        """Gap at the ultimate strength, P_lim / k [m]."""
        return self.p_lim / self.k

    def scaled(self, factor: float) -> CZMParams:
        """The same homogenised law for grains ``factor`` times larger (k/factor, gaps*factor)."""
        return CZMParams(
            k=self.k / factor,
            p_lim=self.p_lim,
            p_res=self.p_res,
            delta_res=self.delta_res * factor,
            delta_loss=self.delta_loss * factor,
            gamma=self.gamma,
        )


def as_czm_params(params) -> CZMParams:
    """Accept a :class:`CZMParams` or a mapping with the same keys."""
    if isinstance(params, CZMParams):
        return params
    if isinstance(params, Mapping):
        valid = {f.name for f in fields(CZMParams)}
        unknown = sorted(set(params) - valid)
        if unknown:
            raise ValueError(f"unknown CZM parameter(s) {unknown}; expected keys {sorted(valid)}")
        missing = sorted({f.name for f in fields(CZMParams) if f.name != "gamma"} - set(params))
        if missing:
            raise ValueError(f"CZM parameter(s) {missing} missing from params")
        return CZMParams(**params)
    raise ValueError(
        f"params is a {type(params).__name__}; expected a CZMParams or a mapping of its fields"
    )


def _gap_arrays(delta_n, delta_t):
    dn = np.ascontiguousarray(delta_n, dtype=np.float64)
    dt = np.ascontiguousarray(delta_t, dtype=np.float64)
    for name, a in (("delta_n", dn), ("delta_t", dt)):
        if a.ndim != 1:
            raise ValueError(f"{name} has shape {a.shape}; expected a 1-D array")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains non-finite values; expected finite gaps [m]")
    if dn.shape != dt.shape:
        raise ValueError(
            f"delta_n has length {dn.shape[0]} but delta_t has length {dt.shape[0]}; "
            "expected equal lengths"
        )
    return dn, dt


def _run_path(delta_n, delta_t, params):
    p = as_czm_params(params)
    dn, dt = _gap_arrays(delta_n, delta_t)
    out = [np.empty_like(dn) for _ in range(5)]
    czm_path(dn, dt, p.k, p.p_lim, p.p_res, p.delta_res, p.delta_loss, *out)
    return out


def czm_response(delta_n, delta_t, params):
    """Evaluate the contact law along a gap path, starting from an intact bond.

    Parameters
    ----------
    delta_n : array_like of shape (n,)
        Normal gap at each evaluation [m], opening > 0.
    delta_t : array_like of shape (n,)
        Tangential gap at each evaluation [m].
    params : CZMParams or mapping
        Law parameters (the damping ``gamma`` is not used: no damping here).

    Returns
    -------
    P_n, P_t, D : ndarray of shape (n,)
        Normal stress [Pa] (compression > 0), tangential stress on the node [Pa] (opposes the
        elastic tangential gap) and damage [1] after each evaluation.
    """
    p_n, p_t, dmg, _, _ = _run_path(delta_n, delta_t, params)
    return p_n, p_t, dmg


def czm_work(delta_n, delta_t, params):
    """Work done on a bond along a gap path and how it splits.

    Returns
    -------
    work, elastic, dissipated : ndarray of shape (n,)
        Cumulative work done on the bond (trapezoidal rule in gap space, from zero gaps),
        recoverable energy stored after each evaluation, and their difference, the energy
        dissipated by damage and cohesive sliding [J/m^2].
    """
    _, _, _, energy, work = _run_path(delta_n, delta_t, params)
    return work, energy, work - energy


def czm_step_reference(dn, dt, state, params):
    """Slow, line-by-line transcription of the docs/physics.md pseudo-code: one evaluation.

    ``state`` is a dict with keys ``D``, ``d_max``, ``s``, ``lost``; it is updated in place,
    and ``state["sliding"]`` says whether the shear of a broken contact went past
    ``P_res`` in this evaluation (its slip moved: no tangential stiffness, for the
    dashpot's current stiffness).  Returns ``(P_n, P_t)``.
    """
    p = as_czm_params(params)
    k, p_lim, p_res = p.k, p.p_lim, p.p_res
    d_lim, d_res, d_loss = p.delta_lim, p.delta_res, p.delta_loss

    def clip(x, lo, hi):
        return min(max(x, lo), hi)

    state["sliding"] = False
    if state["lost"]:
        if dn > 0:
            return 0.0, 0.0
        state.update(lost=False, D=1.0, s=dt)
    if state["D"] < 1:
        d_eq = max(max(dn, 0.0), abs(dt))
        if d_eq > state["d_max"]:
            state["d_max"] = d_eq
            state["D"] = clip((d_eq - d_lim) / (d_res - d_lim), 0.0, 1.0)
        D = state["D"]
        if D < 1:
            k_D = ((1 - D) * p_lim + D * p_res) / state["d_max"]
            P_n = -k * dn if dn < 0 else -k_D * dn
            P_t = -k_D * dt
            return P_n, P_t
        state["s"] = dt - clip(dt, -p_res / k, p_res / k)
    if dn > d_loss:
        state["lost"] = True
        return 0.0, 0.0
    P_n = -k * dn if dn <= 0 else -min(k * dn, p_res)
    trial = k * (dt - state["s"])
    if abs(trial) > p_res:
        state["s"] = dt - math.copysign(1.0, trial) * p_res / k
        state["sliding"] = True
    return P_n, -k * (dt - state["s"])


def czm_response_reference(delta_n, delta_t, params):
    """:func:`czm_response` by :func:`czm_step_reference` (slow; for tests)."""
    p = as_czm_params(params)
    dn_a, dt_a = _gap_arrays(delta_n, delta_t)
    state = {"D": 0.0, "d_max": p.delta_lim, "s": 0.0, "lost": False}
    out = []
    for dn, dt in zip(dn_a.tolist(), dt_a.tolist(), strict=True):
        P_n, P_t = czm_step_reference(dn, dt, state, p)
        out.append((P_n, P_t, state["D"]))
    return (
        tuple(np.array(col) for col in zip(*out, strict=True))
        if out
        else (np.zeros(0), np.zeros(0), np.zeros(0))
    )
