"""Discrete cascaded position/velocity PI controller at the control rate, once for
NumPy and ``jax.numpy`` (the simulator and the virtual device run this code).

Per joint, on the encoder's load-angle estimate q̂ (counts → rad):
  velocity estimate  ω̂_k = LPF( (q̂_k − q̂_{k−1}) / Δt ),  first-order, corner f_v;
  position loop      ω_ref = Kp_p e + Ki_p ∫e dt + k_ff ω_ff,   e = q_ref − q̂;
  velocity loop      V = Kp_v (ω_ref − ω̂) + Ki_v ∫(ω_ref − ω̂) dt + k_emf N k_e ω_ref;
  V saturated to ±V_max.  Anti-windup by conditional integration: an
  integrator does not integrate while the output is saturated in the
  direction that would grow it (both loops; the position loop also clamps
  ω_ref to ±ω_max).
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

from .xp import resolve

__all__ = ["DEFAULT_GAINS", "Gains", "ControllerState", "controller_init", "controller_step",
           "gains_from_mapping"]

#: The default gains, per joint (the one copy: the simulator's ``default_gains``, the
#: virtual device and the firmware header take them from here).  Chosen by a measured
#: grid on the default two-axis plant (gimbal-jax sweep, analytic IK, constant-velocity
#: prediction, 3 s runs, scenarios none/S1 × circular/step): kp_vel ∈ {0.2, 0.5, 1},
#: ki_vel ∈ {2, 10}, kp_pos ∈ {10, 25, 50}, ki_pos ∈ {0, 50}; this setting had the
#: lowest summed mean LOS error and no saturated steps.  Not tuned to any paper figure.
DEFAULT_GAINS = {"kp_pos": 50.0, "ki_pos": 50.0, "kp_vel": 1.0, "ki_vel": 10.0, "k_ff": 1.0,
                 "k_emf": 1.0, "vel_filter_hz": 150.0, "omega_max": 4.0, "v_max": 12.0}


class Gains(NamedTuple):
    """Controller gains, (n,) per joint (arrays, so a gain sweep is a vmap).

    kp_pos 1/s; ki_pos 1/s²; kp_vel V·s/rad; ki_vel V/rad; k_ff –; k_emf –;
    vel_filter_hz Hz; omega_max rad/s (load); v_max V.
    """

    kp_pos: Any
    ki_pos: Any
    kp_vel: Any
    ki_vel: Any
    k_ff: Any
    k_emf: Any
    vel_filter_hz: Any
    omega_max: Any
    v_max: Any


class ControllerState(NamedTuple):
    q_prev: Any       #: (n,) rad, previous encoder angle
    omega_hat: Any    #: (n,) rad/s, filtered velocity estimate
    int_pos: Any      #: (n,) rad·s
    int_vel: Any      #: (n,) rad


def gains_from_mapping(gains) -> "Gains":
    """:class:`Gains` from a mapping with (at least) its field names."""
    return Gains(**{k: gains[k] for k in Gains._fields})


def controller_init(q0, xp=None) -> ControllerState:
    xp = resolve(xp, q0)
    z = xp.zeros_like(q0)
    return ControllerState(q_prev=q0, omega_hat=z, int_pos=z, int_vel=z)


def controller_step(g: Gains, s: ControllerState, q_meas, q_ref, omega_ff, dt, gear_ratio,
                    back_emf, xp=None):
    """One control period: returns (voltage (n,) V, state, saturated (n,) bool)."""
    xp = resolve(xp, q_meas, q_ref, s)
    alpha = 1.0 - xp.exp(-2.0 * math.pi * g.vel_filter_hz * dt)
    omega_raw = (q_meas - s.q_prev) / dt
    omega_hat = s.omega_hat + alpha * (omega_raw - s.omega_hat)

    e = q_ref - q_meas
    w_unsat = g.kp_pos * e + g.ki_pos * s.int_pos + g.k_ff * omega_ff
    w_ref = xp.clip(w_unsat, -g.omega_max, g.omega_max)
    pos_sat = (w_unsat != w_ref) & (xp.sign(e) == xp.sign(w_unsat))
    int_pos = xp.where(pos_sat, s.int_pos, s.int_pos + e * dt)

    ev = w_ref - omega_hat
    v_unsat = g.kp_vel * ev + g.ki_vel * s.int_vel + g.k_emf * gear_ratio * back_emf * w_ref
    v = xp.clip(v_unsat, -g.v_max, g.v_max)
    vel_sat = (v_unsat != v) & (xp.sign(ev) == xp.sign(v_unsat))
    int_vel = xp.where(vel_sat, s.int_vel, s.int_vel + ev * dt)
    return v, ControllerState(q_meas, omega_hat, int_pos, int_vel), v_unsat != v
