"""Target trajectories as 3-D points (m, inertial frame = base frame at rest),
once for NumPy and ``jax.numpy``.

A target at distance R moves in geometric azimuth α(t) and elevation ε(t)
(ε up-positive, so the gimbal's elevation joint — positive down — turns by
about −ε):  T = R (cos ε cos α, cos ε sin α, sin ε).

- ``sinusoidal``  α = 30° sin(2π·0.25 t), ε = 10°                    (peak 47 deg/s)
- ``circular``    α = 20° cos(2π·0.2 t), ε = 10° + 20° sin(2π·0.2 t)   (25 deg/s)
- ``step``        α = 0 before 0.5 s, 10° after; ε = 5°        (abrupt target change)
- ``moving20`` / ``moving45``: α a triangle wave between ±60° at 20 / 45 deg/s, ε = 5°

A replicate may start a periodic trajectory at another phase: the target is
then at its time t + φ, φ ∈ [0, period) (``PERIODS_S``; the step has none).
"""
from __future__ import annotations

import math

from .xp import concrete, resolve

from ..names import TRAJECTORIES  # noqa: E402
STEP = TRAJECTORIES.index("step")
STEP_TIME_S = 0.5
DEFAULT_DISTANCE_M = 10.0
#: period (s) of each trajectory, 0 for the aperiodic step
PERIODS_S = (4.0, 5.0, 0.0, 4.0 * 60.0 / 20.0, 4.0 * 60.0 / 45.0)


def trajectory_index(name: str) -> int:
    try:
        return TRAJECTORIES.index(name)
    except ValueError:
        raise ValueError(f"unknown trajectory {name!r}; expected one of "
                         f"{', '.join(TRAJECTORIES)}") from None


def _triangle(t, rate_deg_s, amp_deg, xp):
    """Triangle wave of amplitude amp and slope ±rate, starting at 0 going up (deg)."""
    period = 4.0 * amp_deg / rate_deg_s
    phase = xp.mod(t / period + 0.25, 1.0)            # 0.25 ↔ value 0, rising
    return amp_deg * (4.0 * xp.abs(phase - 0.5) - 1.0) * -1.0


def _candidates(t, xp):
    w_s, w_c = 2 * math.pi * 0.25, 2 * math.pi * 0.2
    return [(lambda: 30.0 * xp.sin(w_s * t), lambda: 10.0 + 0 * t),
            (lambda: 20.0 * xp.cos(w_c * t), lambda: 10.0 + 20.0 * xp.sin(w_c * t)),
            (lambda: xp.where(t >= STEP_TIME_S, 10.0, 0.0) + 0 * t, lambda: 5.0 + 0 * t),
            (lambda: _triangle(t, 20.0, 60.0, xp), lambda: 5.0 + 0 * t),
            (lambda: _triangle(t, 45.0, 60.0, xp), lambda: 5.0 + 0 * t)]


def angles_deg(trajectory, t, xp=None):
    """(α, ε) in degrees of trajectory index at time t (s).  An index known at trace
    time computes only its own trajectory."""
    xp = resolve(xp, trajectory, t)
    cands = _candidates(t, xp)
    k = concrete(trajectory)
    if k is not None and k.ndim == 0:
        a, e = cands[int(k)]
        return a(), e()
    cand_a = xp.stack([a() for a, _ in cands])
    cand_e = xp.stack([e() for _, e in cands])
    return cand_a[trajectory], cand_e[trajectory]


def period_s(trajectory, xp=None):
    """The trajectory's period (s), 0 for the step."""
    xp = resolve(xp, trajectory)
    return xp.asarray(PERIODS_S)[trajectory]


def target_point(trajectory, t, distance=DEFAULT_DISTANCE_M, xp=None):
    """Target (3,) m in the inertial frame at time t (s)."""
    xp = resolve(xp, trajectory, t, distance)
    a, e = angles_deg(trajectory, t, xp)
    a, e = a * (math.pi / 180.0), e * (math.pi / 180.0)
    return distance * xp.stack([xp.cos(e) * xp.cos(a), xp.cos(e) * xp.sin(a), xp.sin(e)])
