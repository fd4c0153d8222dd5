"""Physical initial conditions of a replicate, drawn from its seed
(docs/credibility.md#distinct-replicates), once for NumPy and ``jax.numpy``.

A seed draws, from the counter-based hash (components/rng.py, streams
``IC_STREAM`` and ``IC_STREAM + 1``, apart from S2's streams 0 … n_steps − 1):

- the target's phase: a uniform point of a periodic trajectory's period;
- the rotor's position in the backlash gap: uniform over the free play;
- an initial joint error: normal, SD ``initial_error_deg`` per joint.

So deterministic solvers under deterministic disturbances give distinct runs.
"""
from __future__ import annotations

import math
from typing import Any, NamedTuple

from . import rng
from .xp import resolve

IC_STREAM = 0x7FFF0000


class InitialConditions(NamedTuple):
    phase_s: Any        #: () s, time offset of a periodic target (0 for the step)
    gap_rad: Any        #: (n,) rad, rotor position in the gap, θ/N − q ∈ [−b/2, b/2]
    error_rad: Any      #: (n,) rad, initial joint error added to the IK solution


def initial_conditions(seed, n: int, period_s, backlash_width, *, random_phase=True,
                       random_gap=True, initial_error_deg=0.0, dtype=None,
                       xp=None) -> InitialConditions:
    """The replicate's draws.  seed: uint32; period_s: () s (0 = aperiodic);
    backlash_width: (n,) rad total free play; dtype: float dtype of the results."""
    xp = resolve(xp, seed, period_s, backlash_width)
    dtype = xp.float32 if dtype is None else dtype
    u = rng.uniform(seed, IC_STREAM, (2, n), dtype, xp)
    g = rng.normal(seed, IC_STREAM + 1, (n,), dtype, xp)
    zero = xp.zeros((), dtype)
    phase = (u[0, 0] * period_s).astype(dtype) if random_phase else zero
    gap = (u[1] - 0.5) * backlash_width if random_gap else xp.zeros(n, dtype)
    err = (initial_error_deg * math.pi / 180.0) * g
    return InitialConditions(phase, xp.asarray(gap).astype(dtype), err.astype(dtype))
