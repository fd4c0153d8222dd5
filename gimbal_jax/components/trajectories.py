"""Target trajectories as 3-D points (m, inertial frame = base frame at rest),
once for NumPy and ``jax.numpy``.

A target at distance R moves in geometric azimuth α(t) and elevation ε(t)
(ε up-positive, so the gimbal's elevation joint — positive down — turns by
about −ε):  T = R (cos ε cos α, cos ε sin α, sin ε).

- ``sinusoidal``  α = 30° sin(2π·0.25 t), ε = 10°                    (peak 47 deg/s)
- ``circular``    α = 20° cos(2π·0.2 t), ε = 10° + 20° sin(2π·0.2 t)   (25 deg/s)
- ``step``        α = 0 before 0.5 s, 10° after; ε = 5°        (abrupt target change)
- ``moving20`` / ``moving45``: α a triangle wave between ±60° at 20 / 45 deg/s, ε = 5°
- ``near_limits`` α = 152° + 15° sin(2π·0.25 t), ε = 41° + 3° sin(2π·0.25 t) (α̇ ≤ 23.6°/s):
  on the two-axis geometry the azimuth joint comes to 3° of its +170° stop and the
  elevation joint (≈ −ε) to about 1.1° of its −45° stop at the same instant, both
  inside the limits (the claim "near joint limits", paper §3; tests/test_workspace_claims.py)

A replicate may start a periodic trajectory at another phase: the target is
then at its time t + φ, φ ∈ [0, period) (``PERIODS_S``; the step has none).

**Reversals.**  A triangle wave reverses abruptly at its extremes: α̇ jumps from +ω to
−ω (or back) at trajectory time P/4 + k·P/2, P = 4A/ω (``TRIANGLES``).  These are the
only trajectories with a velocity jump; the sinusoid and the circle turn smoothly and
the step jumps in position (its settling time covers it), so they have none.
:func:`reversal_times` lists a run's reversal instants, :func:`reversals_around` gives
the ones around a time inside a jitted loop (sim/metrics.py's reversal transients).
"""
from __future__ import annotations

import math

from .xp import concrete, resolve

from ..names import TRAJECTORIES  # noqa: E402
STEP = TRAJECTORIES.index("step")
STEP_TIME_S = 0.5
DEFAULT_DISTANCE_M = 10.0
#: the triangle waves: trajectory name → (rate ω deg/s, amplitude A deg)
TRIANGLES = {"moving20": (20.0, 60.0), "moving45": (45.0, 60.0)}
#: near_limits: (azimuth centre, azimuth amplitude, elevation centre, elevation amplitude)
#: deg and frequency Hz (see the module docstring)
NEAR_LIMITS = (152.0, 15.0, 41.0, 3.0, 0.25)
#: period (s) of each trajectory, 0 for the aperiodic step
PERIODS_S = (4.0, 5.0, 0.0, 4.0 * TRIANGLES["moving20"][1] / TRIANGLES["moving20"][0],
             4.0 * TRIANGLES["moving45"][1] / TRIANGLES["moving45"][0], 1.0 / NEAR_LIMITS[4])
#: trajectory time (s) of each trajectory's first reversal and the time between two
#: (0, 0: none): a triangle of period P reverses at P/4 + k·P/2 (see _triangle)
REVERSAL_FIRST_S = tuple(PERIODS_S[i] / 4.0 if name in TRIANGLES else 0.0
                         for i, name in enumerate(TRAJECTORIES))
REVERSAL_SPACING_S = tuple(PERIODS_S[i] / 2.0 if name in TRIANGLES else 0.0
                           for i, name in enumerate(TRAJECTORIES))


def trajectory_index(name: str) -> int:
    try:
        return TRAJECTORIES.index(name)
    except ValueError:
        raise ValueError(f"unknown trajectory {name!r}; expected one of "
                         f"{', '.join(TRAJECTORIES)}") from None


def _triangle(t, rate_deg_s, amp_deg, xp):
    """Triangle wave of amplitude amp and slope ±rate, starting at 0 going up (deg):
    its maximum at t = P/4, its minimum at 3P/4 (P = 4 amp / rate), where it reverses."""
    period = 4.0 * amp_deg / rate_deg_s
    phase = xp.mod(t / period + 0.25, 1.0)            # 0.25 ↔ value 0, rising
    return amp_deg * (4.0 * xp.abs(phase - 0.5) - 1.0) * -1.0


def _candidates(t, xp):
    w_s, w_c = 2 * math.pi * 0.25, 2 * math.pi * 0.2
    a0, da, e0, de, f_n = NEAR_LIMITS
    w_n = 2 * math.pi * f_n
    return [(lambda: 30.0 * xp.sin(w_s * t), lambda: 10.0 + 0 * t),
            (lambda: 20.0 * xp.cos(w_c * t), lambda: 10.0 + 20.0 * xp.sin(w_c * t)),
            (lambda: xp.where(t >= STEP_TIME_S, 10.0, 0.0) + 0 * t, lambda: 5.0 + 0 * t),
            (lambda: _triangle(t, *TRIANGLES["moving20"], xp), lambda: 5.0 + 0 * t),
            (lambda: _triangle(t, *TRIANGLES["moving45"], xp), lambda: 5.0 + 0 * t),
            (lambda: a0 + da * xp.sin(w_n * t), lambda: e0 + de * xp.sin(w_n * t))]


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


def reversal_times(trajectory, duration_s: float, phase_s: float = 0.0) -> list[float]:
    """The run times t ∈ [0, duration_s] (s) at which the target reverses direction, for
    a trajectory (name or index) started at phase phase_s (the target at its time t +
    phase_s); [] for a trajectory without reversals."""
    k = trajectory_index(trajectory) if isinstance(trajectory, str) else int(trajectory)
    first, spacing = REVERSAL_FIRST_S[k], REVERSAL_SPACING_S[k]
    if spacing <= 0.0:
        return []
    j = math.ceil((phase_s - first) / spacing)   # the first reversal at run time ≥ 0
    out = []
    while first + j * spacing - phase_s <= duration_s:
        out.append(first + j * spacing - phase_s)
        j += 1
    return [t for t in out if t >= 0.0]


def reversals_around(trajectory, t, phase=0.0, xp=None):
    """(t_last, t_next, has): the run times (s) of the last reversal at or before run time t
    and of the next one after it, and whether the trajectory (index, traced or not)
    reverses at all (t_last, t_next meaningless where not); the same instants as
    :func:`reversal_times`, elementwise for a jitted loop."""
    xp = resolve(xp, trajectory, t, phase)
    dtype = getattr(t, "dtype", None)
    first = xp.asarray(REVERSAL_FIRST_S, dtype=dtype)[trajectory]
    spacing = xp.asarray(REVERSAL_SPACING_S, dtype=dtype)[trajectory]
    has = spacing > 0.0
    sp = xp.where(has, spacing, 1.0)
    t_last = first + xp.floor((t + phase - first) / sp) * sp - phase
    return t_last, t_last + sp, has
