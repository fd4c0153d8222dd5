"""Setpoint planner of the hardware loop (no JAX): IK of the trajectory target,
rate feed-forward, joint-limit and slew clamps.

The same planner serves the host loop (:mod:`gimbal_jax.hil.host`) and the
lockstep reference simulation (:mod:`gimbal_jax.hil.reference`).
"""
from __future__ import annotations

import numpy as np

from ..components import trajectories as _traj
from .timing import FF_STEP_S

__all__ = ["Planner", "minimum_jerk", "target_point"]


def target_point(trajectory: int, t: float, distance: float = 10.0) -> np.ndarray:
    """Target (3,) m, base frame, at trajectory time t s (components/trajectories.py)."""
    return _traj.target_point(np.int32(trajectory), np.float64(t), distance, np)


class Planner:
    """Setpoints: IK of the trajectory target, rate feed-forward, limit and slew clamps
    (the same code for the hardware loop and :func:`simulate_reference`).

    phase_s: the trajectory's start phase φ (s): at trajectory time t the target is at
    its time t + φ, as a simulated replicate's (components/trajectories.py)."""

    def __init__(self, solver, trajectory: int, ik_rate_hz: float, max_slew: float,
                 margin: float, ff_dt: float = FF_STEP_S, phase_s: float = 0.0):
        self.solver = solver
        self.trajectory = trajectory
        self.phase_s = float(phase_s)
        self.period = 1.0 / ik_rate_hz
        self.max_slew = max_slew
        lim = solver.chain["limits"]
        self.lo, self.hi = lim[:, 0] + margin, lim[:, 1] - margin
        self.ff_dt = ff_dt
        self.q_ik = None
        self.q_cmd = None

    def target(self, t: float) -> np.ndarray:
        """Target (3,) m, base frame, at trajectory time t s (the phase added)."""
        return target_point(self.trajectory, t + self.phase_s)

    def ik(self, t: float, q_prev) -> np.ndarray:
        q, _ = self.solver.solve(self.target(t), q_prev)
        return q

    def plan(self, t: float, q_meas) -> tuple[np.ndarray, np.ndarray]:
        """(q_cmd, qd_ff) for trajectory time t: in limits, slew-limited from the last."""
        prev = self.q_ik if self.q_ik is not None else np.asarray(q_meas, float)
        q = self.ik(t, prev)
        q2 = self.ik(t + self.ff_dt, q)
        self.q_ik = q
        ff = (q2 - q) / self.ff_dt
        base = self.q_cmd if self.q_cmd is not None else np.asarray(q_meas, float)
        step = self.max_slew * self.period
        q_cmd = np.clip(base + np.clip(q - base, -step, step), self.lo, self.hi)
        slewed = np.abs(q - base) > step
        ff = np.where(slewed, np.sign(q - base) * self.max_slew, ff)
        ff = np.clip(ff, -self.max_slew, self.max_slew)
        ff = np.where((q_cmd <= self.lo) & (ff < 0) | (q_cmd >= self.hi) & (ff > 0), 0.0, ff)
        self.q_cmd = q_cmd
        return q_cmd, ff

    def restart(self, q_meas):
        """After a reconnect: slew from where the gimbal is."""
        self.q_cmd = np.asarray(q_meas, float)

    def in_limits(self, q, ff) -> bool:
        """The check every outgoing command gets (after float32 rounding)."""
        lim = self.solver.chain["limits"]
        return bool(np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
                    and np.all(np.abs(ff) <= self.max_slew * (1 + 1e-6)))


def minimum_jerk(q0, q1, T: float, s: float):
    """(q, q̇) at phase s ∈ [0, 1] of a minimum-jerk move q0 → q1 lasting T s."""
    d = np.asarray(q1, float) - np.asarray(q0, float)
    q = q0 + d * (10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5)
    qd = d / T * (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4)
    return q, qd


