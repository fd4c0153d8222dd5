"""Setpoint prediction between IK updates, once for NumPy and ``jax.numpy``.

The IK runs at the paper's 50 Hz (period T); the controller runs every Δt.  At
each IK update k the predictor takes the new solution z_k (n,) rad (joint space)
and keeps an estimate (x̂, v̂, â) of the reference's angle, rate and
acceleration; between updates, at τ = t − t_k ∈ [0, T), the controller gets

    q_r(τ) = x̂ + v̂ τ + â τ²/2,   q̇_r(τ) = v̂ + â τ,   q̈_r(τ) = â.          (P0)

Kinds (``PREDICTORS``; the index is static, chosen in config):

``hold``                  x̂ = z_k, v̂ = â = 0 (the paper's held setpoint);
``constant_velocity``     x̂ = z_k, v̂ = (z_k − z_{k−1})/T, â = 0;
``constant_acceleration`` â = (z_k − 2 z_{k−1} + z_{k−2})/T², v̂ = (z_k − z_{k−1})/T + â T/2,
                          x̂ = z_k (second-order backward differences at t_k);
``alpha_beta``            x⁻ = x̂ + v̂ T, r = z_k − x⁻, x̂ = x⁻ + α r, v̂ = v̂ + β r / T
                          (Kalata 1984, "The tracking index", IEEE TAES 20(2));
``kalman``                the steady-state Kalman filter of the constant-velocity model
                          with white acceleration, which *is* an alpha-beta filter whose
                          gains follow from the tracking index λ = σ_a T² / σ_z
                          (Kalata 1984; Bar-Shalom, Li & Kirubarajan 2001 §6.5, the
                          piecewise-constant white-acceleration model):
                              r = (4 + λ − √(8λ + λ²)) / 4,  α = 1 − r²,
                              β = 2 (2 − α) − 4 √(1 − α).

Parameters (:class:`PredictorParams`, arrays, so a sweep or ``gimbal-jax tune``
can vary them): ``alpha``, ``beta`` (alpha_beta), ``tracking_index`` (kalman).
"""
from __future__ import annotations

from typing import Any, NamedTuple

from .xp import resolve

from ..names import PREDICTORS  # noqa: E402
HOLD, CV, CA, ALPHA_BETA, KALMAN = range(len(PREDICTORS))
#: names accepted for backward compatibility (the old ``prediction`` option)
from ..names import PREDICTOR_ALIASES as ALIASES  # noqa: E402

__all__ = ["PREDICTORS", "ALIASES", "PredictorParams", "PredictorState", "predictor_index",
           "predictor_init", "predictor_update", "predictor_output", "kalman_gains",
           "default_predictor_params"]


class PredictorParams(NamedTuple):
    """alpha, beta (–): alpha-beta gains, 0 < α ≤ 1, 0 < β < 4 − 2α (stability);
    tracking_index (–): λ of the ``kalman`` kind, > 0.  Each () or (n,)."""

    alpha: Any
    beta: Any
    tracking_index: Any


class PredictorState(NamedTuple):
    """x, v, a: (n,) rad, rad/s, rad/s² estimates at the last update; z1, z2: (n,) rad,
    the previous two IK solutions."""

    x: Any
    v: Any
    a: Any
    z1: Any
    z2: Any


def predictor_index(name: str) -> int:
    name = ALIASES.get(name, name)
    if name not in PREDICTORS:
        raise ValueError(f"unknown predictor {name!r}; expected one of {', '.join(PREDICTORS)}")
    return PREDICTORS.index(name)


def default_predictor_params(xp=None, dtype=None) -> PredictorParams:
    """α = 0.5, β = 0.2 [E] (moderate smoothing); λ = 1 [E]."""
    import numpy as np
    xp = xp or np
    f = lambda v: xp.asarray(v, dtype)
    return PredictorParams(alpha=f(0.5), beta=f(0.2), tracking_index=f(1.0))


def kalman_gains(tracking_index, xp=None):
    """(α, β) of the steady-state constant-velocity Kalman filter for tracking index λ."""
    xp = resolve(xp, tracking_index)
    lam = tracking_index
    r = (4.0 + lam - xp.sqrt(8.0 * lam + lam * lam)) / 4.0
    alpha = 1.0 - r * r
    beta = 2.0 * (2.0 - alpha) - 4.0 * xp.sqrt(xp.maximum(1.0 - alpha, 0.0))
    return alpha, beta


def predictor_init(z0, xp=None) -> PredictorState:
    """At rest on the initial solution z0 (n,)."""
    xp = resolve(xp, z0)
    zero = xp.zeros_like(z0)
    return PredictorState(x=z0, v=zero, a=zero, z1=z0, z2=z0)


def predictor_update(kind: int, params: PredictorParams, s: PredictorState, z, T, xp=None
                     ) -> PredictorState:
    """The state after the IK update z (n,) rad; T (s) the IK period; kind static."""
    xp = resolve(xp, z, s)
    zero = xp.zeros_like(z)
    if kind == HOLD:
        x, v, a = z, zero, zero
    elif kind == CV:
        x, v, a = z, (z - s.z1) / T, zero
    elif kind == CA:
        a = (z - 2.0 * s.z1 + s.z2) / (T * T)
        x, v = z, (z - s.z1) / T + 0.5 * a * T
    elif kind in (ALPHA_BETA, KALMAN):
        if kind == KALMAN:
            alpha, beta = kalman_gains(params.tracking_index, xp)
        else:
            alpha, beta = params.alpha, params.beta
        x_pred = s.x + s.v * T
        r = z - x_pred
        x, v, a = x_pred + alpha * r, s.v + beta * r / T, zero
    else:
        raise ValueError(f"unknown predictor index {kind}")
    return PredictorState(x=x, v=v, a=a, z1=z, z2=s.z1)


def predictor_output(s: PredictorState, tau):
    """(q_r, q̇_r, q̈_r), each (n,), at τ = t − t_update s, eq. (P0)."""
    return s.x + s.v * tau + 0.5 * s.a * tau * tau, s.v + s.a * tau, s.a
