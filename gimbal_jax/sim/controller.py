"""The cascaded PI controller (components/controller.py) under ``jax.numpy``, and the
default gains."""
from __future__ import annotations

import jax.numpy as jnp

from ..components import controller as _shared
from ..components.controller import ControllerState, Gains  # noqa: F401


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
    return _shared.controller_init(q0, jnp)


def controller_step(g: Gains, s: ControllerState, q_meas, q_ref, omega_ff, dt,
                    gear_ratio, back_emf):
    """One control period: returns (voltage (n,) V, state, saturated (n,) bool)."""
    return _shared.controller_step(g, s, q_meas, q_ref, omega_ff, dt, gear_ratio, back_emf, jnp)
