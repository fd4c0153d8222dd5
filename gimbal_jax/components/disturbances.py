"""Disturbance torques on the joint axes (paper Table 2), once for NumPy and JAX.

S1  sinusoid 0.05 N·m at 0.5 Hz, active in [1, 5) s;
S2  random torque, active in [1, 5) s, per joint, specified by its one-sided power
    spectral density S_τ (N²·m²/Hz) so that it does not change with the control
    rate: drawn once per control period Δt, uniform in ±a with
        σ² = S_τ / (2 Δt),  a = √3 σ                                     (D1)
    (white noise of one-sided PSD S_τ up to the Nyquist frequency 1/(2Δt) has
    per-sample variance S_τ/(2Δt)).  The default S_τ is the paper's "uniform in
    ±0.08 N·m per 1 kHz step": S_τ = 2 Δt a²/3 = 4.27e-6 N²·m²/Hz;
S3  step 0.10 N·m during [2, 2.1) s;
``none`` no torque; ``base`` no torque but the base (platform) rotates — the
plant's base-rate profile is switched on by the case builder (sim/batch.py).
All disturbances act on the load side of every joint axis.
"""
from __future__ import annotations

import math

from . import rng
from .xp import concrete, resolve

from ..names import SCENARIOS  # noqa: E402
NONE, S1, S2, S3, BASE = range(len(SCENARIOS))  # the indices of SCENARIOS

S1_AMPLITUDE_NM, S1_FREQUENCY_HZ = 0.05, 0.5
S2_PAPER_AMPLITUDE_NM, S2_PAPER_RATE_HZ = 0.08, 1000.0
#: S2's one-sided torque PSD (N²·m²/Hz), (D1) from the paper's ±0.08 N·m at 1 kHz
S2_PSD_NM2_PER_HZ = 2.0 / S2_PAPER_RATE_HZ * S2_PAPER_AMPLITUDE_NM ** 2 / 3.0
S3_AMPLITUDE_NM, S3_START_S, S3_END_S = 0.10, 2.0, 2.1
WINDOW_S = (1.0, 5.0)
#: hash-RNG stream offset of S2's draws (stream = offset + control step)
S2_STREAM = 0


def scenario_index(name: str) -> int:
    try:
        return SCENARIOS.index(name)
    except ValueError:
        raise ValueError(f"unknown scenario {name!r}; expected one of {', '.join(SCENARIOS)}") \
            from None


def s2_amplitude(dt, psd=S2_PSD_NM2_PER_HZ):
    """Half-width a (N·m) of S2's uniform draws for control period dt (s), (D1)."""
    return math.sqrt(3.0 * psd / (2.0 * dt))


def disturbance_torque(scenario, t, step, seed, n_joints: int, dt, scale=1.0, xp=None):
    """Torque (n,) N·m at time t (s) of control step ``step`` for a scenario index.

    ``seed`` (uint32) drives S2's per-step draws (counter-based, reproducible);
    ``dt`` (s, a Python float) is the control period S2 is drawn at; ``scale``
    multiplies every amplitude (1 = the paper's values; S2's PSD by scale²).
    """
    xp = resolve(xp, t, seed, scenario)
    ft = xp.asarray(t).dtype
    k = concrete(scenario)
    ones = xp.ones(n_joints, ft)
    if k is not None and k.ndim == 0 and int(k) in (NONE, BASE):   # no torque
        return xp.zeros(n_joints, ft)
    active = (t >= WINDOW_S[0]) & (t < WINDOW_S[1])
    s3 = xp.where((t >= S3_START_S) & (t < S3_END_S), S3_AMPLITUDE_NM, 0.0) * ones
    if k is not None and k.ndim == 0 and int(k) == S3:  # only what the scenario uses
        return (scale * s3).astype(ft)
    s1 = S1_AMPLITUDE_NM * xp.sin(2 * math.pi * S1_FREQUENCY_HZ * t) * ones
    if k is not None and k.ndim == 0 and int(k) == S1:
        return (scale * xp.where(active, s1, 0.0)).astype(ft)
    s2 = s2_amplitude(dt) * (2.0 * rng.uniform(seed, S2_STREAM + step, (n_joints,), ft, xp) - 1.0)
    tau = xp.where(scenario == S1, s1, 0.0)
    tau = xp.where(scenario == S2, s2, tau)
    tau = xp.where(active, tau, 0.0)
    tau = xp.where(scenario == S3, s3, tau)
    return (scale * tau).astype(ft)
