"""Two-node motor thermal model (winding ↔ housing ↔ ambient) and I²t helpers.

Written once against an array namespace (NumPy or ``jax.numpy``; see
:mod:`gimbal_jax.components.xp`); elementwise over per-joint ``(n,)`` arrays
(scalars broadcast), no Python decisions on array values.

Model (the thermal network of a Faulhaber-style data sheet)
------------------------------------------------------------
State: temperature rises above ambient, K — winding T_w and housing T_h.

(T1) C_1 = τ_w1 / R_th1,   C_2 = τ_w2 / R_th2                         [J/K]
     from the data sheet's thermal resistances R_th1 (winding–housing) and
     R_th2 (housing–ambient), K/W, and thermal time constants τ_w1 (winding) and
     τ_w2 (housing), s.
(T2) C_1 dT_w/dt = P − (T_w − T_h)/R_th1
     C_2 dT_h/dt = (T_w − T_h)/R_th1 − T_h/R_th2
     i.e. ẋ = A x + b P with x = (T_w, T_h), b = (1/C_1, 0),
     A = [[−1/(R_th1 C_1),  1/(R_th1 C_1)],
          [ 1/(R_th1 C_2), −(1/R_th1 + 1/R_th2)/C_2]].
(T3) Steady state under constant P: T_w = P (R_th1 + R_th2),  T_h = P R_th2.
(T4) Exact zero-order-hold discretisation (P held over Δt):
     x_{k+1} = x_k + D (x_k − P r),  D = e^{AΔt} − I,  r = (R_th1 + R_th2, R_th2),
     with D from Sylvester's formula on the two real negative eigenvalues
     λ_f < λ_s < 0 of A and expm1 (no cancellation for Δt ≪ τ):
     D = [E_f (A − λ_s I) − E_s (A − λ_f I)] / (λ_f − λ_s),  E = expm1(λ Δt).
     Exact for any Δt (and so unconditionally stable: the eigenvalues of
     I + D are e^{λΔt} ∈ (0, 1)); at Δt = 1 ms ≪ τ it is also accurate in float32.
(T5) Copper loss P = R(T) i²,  R(T) = R_ref (1 + α_Cu (T − T_ref)),
     α_Cu = 0.0039 /K, T_ref = 22 °C (the data sheet's reference temperature).
(T6) Rated (thermal) continuous current: the current whose copper loss at the
     hot resistance brings the winding to its maximum in steady state,
     I_N = √(ΔT / ((R_th1 + R_th2) · R(T_max))),  ΔT = T_max − T_ambient.
(T7) I²t:  ∫ i² dt over a run of length T;  I_rms = √(∫ i² dt / T); the winding
     stays within its rating on average when I_rms ≤ I_N (an average criterion:
     the two-node model (T2) is the transient check).
"""
from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np

from .xp import resolve

__all__ = [
    "ALPHA_CU", "T_REF_C",
    "ThermalParams", "ThermalCoeffs", "ThermalState",
    "thermal_params", "thermal_params_from_config", "thermal_discretise", "thermal_init",
    "thermal_step", "thermal_steady_state", "thermal_time_constants",
    "copper_loss", "winding_resistance", "winding_over_limit", "rated_current",
    "i2t_accumulate", "rms_current", "i2t_ratio",
]

ALPHA_CU = 0.0039   # 1/K, temperature coefficient of copper resistance
T_REF_C = 22.0      # °C, reference temperature of the data sheet's terminal resistance


class ThermalParams(NamedTuple):
    """R1 = R_th1, R2 = R_th2 (K/W); C1, C2 (J/K) from eq. (T1).  Each (n,) or scalar."""

    R1: Any
    R2: Any
    C1: Any
    C2: Any


class ThermalCoeffs(NamedTuple):
    """The exact step (T4) for one Δt: D = e^{AΔt} − I as d11, d12, d21, d22 and the
    steady-state rise per watt r = (r_w, r_h) = (R_th1 + R_th2, R_th2), K/W."""

    d11: Any
    d12: Any
    d21: Any
    d22: Any
    r_w: Any
    r_h: Any


class ThermalState(NamedTuple):
    """winding, housing: (n,) temperature rises above ambient, K."""

    winding: Any
    housing: Any


def thermal_params(R_th1, R_th2, tau_w1, tau_w2, xp=None) -> ThermalParams:
    """Capacitances from the data sheet, eq. (T1): C_1 = τ_w1/R_th1, C_2 = τ_w2/R_th2.

    R_th1, R_th2 in K/W; tau_w1, tau_w2 in s; (n,) or scalars.
    """
    return ThermalParams(R1=R_th1, R2=R_th2, C1=tau_w1 / R_th1, C2=tau_w2 / R_th2)


def thermal_params_from_config(motor_cfg, n=None, xp=None) -> ThermalParams:
    """:func:`thermal_params` from a ``hardware.motor`` config section (any object with
    ``thermal_resistance_winding_housing_K_per_W``,
    ``thermal_resistance_housing_ambient_K_per_W``, ``thermal_time_constant_winding_s``
    and ``thermal_time_constant_housing_s``); with ``n``, fields are (n,) arrays."""
    xp = np if xp is None else xp
    vals = (motor_cfg.thermal_resistance_winding_housing_K_per_W,
            motor_cfg.thermal_resistance_housing_ambient_K_per_W,
            motor_cfg.thermal_time_constant_winding_s,
            motor_cfg.thermal_time_constant_housing_s)
    if n is not None:
        vals = tuple(xp.full((n,), float(v)) for v in vals)
    return thermal_params(*vals, xp=xp)


def _system(p: ThermalParams, xp):
    """Entries of A (T2) and its eigenvalues λ_f < λ_s < 0, computed without cancellation."""
    a11 = -1.0 / (p.R1 * p.C1)
    a12 = 1.0 / (p.R1 * p.C1)
    a21 = 1.0 / (p.R1 * p.C2)
    a22 = -(1.0 / p.R1 + 1.0 / p.R2) / p.C2
    half_tr = 0.5 * (a11 + a22)
    # discriminant written as a sum of positive terms: always real for an RC network
    q = xp.sqrt((0.5 * (a11 - a22)) ** 2 + a12 * a21)
    lam_f = half_tr - q                                  # the larger magnitude: no cancellation
    lam_s = (a11 * a22 - a12 * a21) / lam_f              # det / λ_f (= λ_s)
    return a11, a12, a21, a22, lam_f, lam_s


def thermal_time_constants(params: ThermalParams, xp=None):
    """The coupled network's own time constants (−1/λ_f, −1/λ_s), s, each (n,).

    They are close to, but not equal to, the data sheet's τ_w1 and τ_w2 (those are
    each node's R·C alone); for the 2232 SR defaults: 8.4 s and 535 s for 9 s and 500 s.
    """
    xp = resolve(xp, *params)
    *_, lam_f, lam_s = _system(params, xp)
    return -1.0 / lam_f, -1.0 / lam_s


def thermal_discretise(params: ThermalParams, dt, xp=None) -> ThermalCoeffs:
    """The exact ZOH step (T4) for a step of ``dt`` s.  Compute once per run (pure
    arithmetic, traced once under ``jit``).  On compile-time constants XLA may fold it
    after rewriting it, differently per program: sim/loop.py passes the parameters
    through ``jax.lax.optimization_barrier`` so that every program computes it as written."""
    xp = resolve(xp, *params, dt)
    a11, a12, a21, a22, lf, ls = _system(params, xp)
    ef = xp.expm1(lf * dt)
    es = xp.expm1(ls * dt)
    den = lf - ls
    cross = (ef - es) / den
    d11 = (ef * (a11 - ls) - es * (a11 - lf)) / den
    d22 = (ef * (a22 - ls) - es * (a22 - lf)) / den
    return ThermalCoeffs(d11=d11, d12=a12 * cross, d21=a21 * cross, d22=d22,
                         r_w=params.R1 + params.R2, r_h=params.R2)


def thermal_init(like, xp=None) -> ThermalState:
    """Cold start (both nodes at ambient): zero rises shaped like ``like`` (n,)."""
    xp = resolve(xp, like)
    z = xp.zeros_like(xp.asarray(like, dtype=float))
    return ThermalState(winding=z, housing=z + 0.0)


def thermal_step(coeffs: ThermalCoeffs, state: ThermalState, power, xp=None) -> ThermalState:
    """Advance the rises by one step with copper loss ``power`` (n,) W held over it,
    eq. (T4): x ← x + D (x − P r).  Exact for the Δt of ``coeffs``."""
    ew = state.winding - power * coeffs.r_w
    eh = state.housing - power * coeffs.r_h
    return ThermalState(winding=state.winding + coeffs.d11 * ew + coeffs.d12 * eh,
                        housing=state.housing + coeffs.d21 * ew + coeffs.d22 * eh)


def thermal_steady_state(params: ThermalParams, power, xp=None) -> ThermalState:
    """Steady rises under constant ``power`` (n,) W, eq. (T3):
    T_w = P (R_th1 + R_th2), T_h = P R_th2."""
    return ThermalState(winding=power * (params.R1 + params.R2), housing=power * params.R2)


def copper_loss(current, resistance, xp=None):
    """P = R i², W, eq. (T5); current (n,) A, resistance (n,) Ω (cold or hot)."""
    return resistance * current * current


def winding_resistance(resistance_ref, winding_C, alpha=ALPHA_CU, ref_C=T_REF_C, xp=None):
    """R(T) = R_ref (1 + α (T − T_ref)), Ω, eq. (T5); winding_C (n,) the winding
    temperature in °C (ambient + rise), resistance_ref at ``ref_C`` (22 °C)."""
    return resistance_ref * (1.0 + alpha * (winding_C - ref_C))


def winding_over_limit(T_rise, ambient_C, max_C, xp=None):
    """Flag (n,) bool: the winding would pass its rated temperature,
    ambient + T_w > max.  T_rise (n,) K is the winding rise (``ThermalState.winding``);
    ambient_C and max_C in °C.  Combine over time with ``any``/``max`` as needed."""
    return ambient_C + T_rise > max_C


def rated_current(R_th1, R_th2, resistance_ref, max_winding_C, ambient_C,
                  alpha=ALPHA_CU, ref_C=T_REF_C, xp=None):
    """Continuous current that brings the winding to ``max_winding_C`` in steady
    state at ``ambient_C``, eq. (T6), A:
    I_N = √((T_max − T_amb) / ((R_th1 + R_th2) · R_ref (1 + α (T_max − T_ref)))).
    Works on Python floats too (returns a NumPy float)."""
    xp = resolve(xp, R_th1, R_th2, resistance_ref, max_winding_C, ambient_C)
    r_hot = winding_resistance(resistance_ref, max_winding_C, alpha, ref_C)
    return xp.sqrt((max_winding_C - ambient_C) / ((R_th1 + R_th2) * r_hot))


def i2t_accumulate(acc, current, dt, xp=None):
    """Running ∫ i² dt, A²·s (T7): acc (n,) + i² Δt for current (n,) A held over dt."""
    return acc + current * current * dt


def rms_current(i2t, duration, xp=None):
    """I_rms = √(∫ i² dt / T), A (T7); i2t (n,) A²·s, duration T in s."""
    xp = resolve(xp, i2t, duration)
    return xp.sqrt(i2t / duration)


def i2t_ratio(i_rms, rated, xp=None):
    """(I_rms / I_N)², the share of the continuous thermal rating used on average
    (T7); > 1 means the run exceeds the motor's rated current."""
    return (i_rms / rated) ** 2
