"""Target trajectories: the shared implementation (components/trajectories.py)
under ``jax.numpy``; see there for the definitions."""
from __future__ import annotations

import jax.numpy as jnp

from ..components import trajectories as _shared
from ..components.trajectories import (DEFAULT_DISTANCE_M, PERIODS_S, STEP_TIME_S,
                                       TRAJECTORIES, trajectory_index)

__all__ = ["DEFAULT_DISTANCE_M", "PERIODS_S", "STEP_TIME_S", "TRAJECTORIES", "angles_deg",
           "period_s", "target_point", "trajectory_index"]


def angles_deg(trajectory, t):
    """(α, ε) deg of trajectory index at time t (s)."""
    return _shared.angles_deg(trajectory, t, jnp)


def period_s(trajectory):
    return _shared.period_s(trajectory, jnp)


def target_point(trajectory, t, distance=DEFAULT_DISTANCE_M):
    """Target (3,) m in the inertial frame at time t (s)."""
    return _shared.target_point(trajectory, t, distance, jnp)
