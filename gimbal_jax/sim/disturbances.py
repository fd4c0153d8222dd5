"""Disturbance torques on the joint axes, exactly as the paper's Table 2.

S1  sinusoid 0.05 N·m at 0.5 Hz, active in [1, 5] s;
S2  uniform random in [−0.08, 0.08] N·m drawn every control step (1 kHz), per
    joint, active in [1, 5] s;
S3  step 0.10 N·m during [2, 2.1] s;
``none`` no torque; ``base`` no torque but the base (platform) rotates — the
plant's base-rate profile is switched on by the case builder (batch.py).
All disturbances act on the load side of every joint axis.
"""
from __future__ import annotations

import jax.numpy as jnp

from ..model.static import concrete
from ..solvers.rng import uniform

SCENARIOS = ("none", "S1", "S2", "S3", "base")

S1_AMPLITUDE_NM, S1_FREQUENCY_HZ = 0.05, 0.5
S2_AMPLITUDE_NM = 0.08
S3_AMPLITUDE_NM, S3_START_S, S3_END_S = 0.10, 2.0, 2.1
WINDOW_S = (1.0, 5.0)


def scenario_index(name: str) -> int:
    try:
        return SCENARIOS.index(name)
    except ValueError:
        raise ValueError(f"unknown scenario {name!r}; expected one of {', '.join(SCENARIOS)}") \
            from None


def disturbance_torque(scenario: jnp.ndarray, t: jnp.ndarray, step: jnp.ndarray, seed,
                       n_joints: int, scale: jnp.ndarray = 1.0) -> jnp.ndarray:
    """Torque (n,) N·m at time t (s) of control step ``step`` for scenario index.

    ``seed`` (uint32) drives S2's per-step draws (counter-based, reproducible);
    ``scale`` multiplies every amplitude (1 = the paper's values).
    """
    dt = t.dtype
    k = concrete(scenario)
    if k is not None and k.ndim == 0 and int(k) in (0, 4):   # none / base: no torque
        return jnp.zeros(n_joints, dt)
    active = (t >= WINDOW_S[0]) & (t < WINDOW_S[1])
    s1 = S1_AMPLITUDE_NM * jnp.sin(2 * jnp.pi * S1_FREQUENCY_HZ * t) * jnp.ones(n_joints, dt)
    s2 = S2_AMPLITUDE_NM * (2.0 * uniform(seed, step, (n_joints,), dt) - 1.0)
    s3 = jnp.where((t >= S3_START_S) & (t < S3_END_S), S3_AMPLITUDE_NM, 0.0) * jnp.ones(n_joints, dt)
    tau = jnp.where(scenario == 1, s1, 0.0)
    tau = jnp.where(scenario == 2, s2, tau)
    tau = jnp.where(active, tau, 0.0)
    tau = jnp.where(scenario == 3, s3, tau)
    return (scale * tau).astype(dt)
