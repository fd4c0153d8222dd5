"""Disturbance torques (paper Table 2): the shared implementation
(components/disturbances.py) under ``jax.numpy``; see there for S1–S3 and S2's PSD."""
from __future__ import annotations

import jax.numpy as jnp

from ..components import disturbances as _shared
from ..components.disturbances import (S1_AMPLITUDE_NM, S1_FREQUENCY_HZ,
                                       S2_PSD_NM2_PER_HZ, S3_AMPLITUDE_NM, S3_END_S,
                                       S3_START_S, SCENARIOS, WINDOW_S, s2_amplitude,
                                       scenario_index)

__all__ = ["S1_AMPLITUDE_NM", "S1_FREQUENCY_HZ", "S2_PSD_NM2_PER_HZ", "S3_AMPLITUDE_NM",
           "S3_END_S", "S3_START_S", "SCENARIOS", "WINDOW_S", "disturbance_torque",
           "s2_amplitude", "scenario_index"]


def disturbance_torque(scenario, t, step, seed, n_joints: int, dt, scale=1.0):
    """Torque (n,) N·m at time t (s) of control step ``step`` (period dt s)."""
    return _shared.disturbance_torque(scenario, t, step, jnp.asarray(seed), n_joints, dt,
                                      scale, jnp)
