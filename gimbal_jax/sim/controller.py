"""Discrete cascaded position/velocity PI controller at the control rate (1 kHz).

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

from typing import NamedTuple

import jax.numpy as jnp


class Gains(NamedTuple):
    """Controller gains, (n,) per joint (arrays, so a gain sweep is a vmap).

    kp_pos 1/s; ki_pos 1/s²; kp_vel V·s/rad; ki_vel V/rad; k_ff –; k_emf –;
    vel_filter_hz Hz; omega_max rad/s (load); v_max V.
    """

    kp_pos: jnp.ndarray
    ki_pos: jnp.ndarray
    kp_vel: jnp.ndarray
    ki_vel: jnp.ndarray
    k_ff: jnp.ndarray
    k_emf: jnp.ndarray
    vel_filter_hz: jnp.ndarray
    omega_max: jnp.ndarray
    v_max: jnp.ndarray


class ControllerState(NamedTuple):
    q_prev: jnp.ndarray       #: (n,) rad, previous encoder angle
    omega_hat: jnp.ndarray    #: (n,) rad/s, filtered velocity estimate
    int_pos: jnp.ndarray      #: (n,) rad·s
    int_vel: jnp.ndarray      #: (n,) rad


def default_gains(n_joints: int = 2, dtype=None) -> Gains:
    """Default gains, chosen by a measured grid on the default two-axis plant.

    Grid (gimbal-jax sweep, analytic IK, constant-velocity prediction, 3 s runs,
    scenarios none/S1 × circular/step): kp_vel ∈ {0.2, 0.5, 1}, ki_vel ∈ {2, 10},
    kp_pos ∈ {10, 25, 50}, ki_pos ∈ {0, 50}; this setting had the lowest summed
    mean LOS error and no saturated steps.  Not tuned to any paper figure.
    """
    f = lambda x: jnp.full((n_joints,), x, dtype)
    return Gains(kp_pos=f(50.0), ki_pos=f(50.0), kp_vel=f(1.0), ki_vel=f(10.0), k_ff=f(1.0),
                 k_emf=f(1.0), vel_filter_hz=f(150.0), omega_max=f(4.0), v_max=f(12.0))


def controller_init(q0: jnp.ndarray) -> ControllerState:
    z = jnp.zeros_like(q0)
    return ControllerState(q_prev=q0, omega_hat=z, int_pos=z, int_vel=z)


def controller_step(g: Gains, s: ControllerState, q_meas, q_ref, omega_ff, dt,
                    gear_ratio, back_emf):
    """One control period: returns (voltage (n,) V, state, saturated (n,) bool)."""
    alpha = 1.0 - jnp.exp(-2.0 * jnp.pi * g.vel_filter_hz * dt)
    omega_raw = (q_meas - s.q_prev) / dt
    omega_hat = s.omega_hat + alpha * (omega_raw - s.omega_hat)

    e = q_ref - q_meas
    w_unsat = g.kp_pos * e + g.ki_pos * s.int_pos + g.k_ff * omega_ff
    w_ref = jnp.clip(w_unsat, -g.omega_max, g.omega_max)
    pos_sat = (w_unsat != w_ref) & (jnp.sign(e) == jnp.sign(w_unsat))
    int_pos = jnp.where(pos_sat, s.int_pos, s.int_pos + e * dt)

    ev = w_ref - omega_hat
    v_unsat = g.kp_vel * ev + g.ki_vel * s.int_vel + g.k_emf * gear_ratio * back_emf * w_ref
    v = jnp.clip(v_unsat, -g.v_max, g.v_max)
    vel_sat = (v_unsat != v) & (jnp.sign(ev) == jnp.sign(v_unsat))
    int_vel = jnp.where(vel_sat, s.int_vel, s.int_vel + ev * dt)
    return v, ControllerState(q_meas, omega_hat, int_pos, int_vel), v_unsat != v
