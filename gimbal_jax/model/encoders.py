"""Incremental encoders: quantisation of a shaft angle into counts, optional noise.

An encoder of C cycles per revolution decoded ×Q (quadrature) gives C·Q counts
per revolution of the shaft it sits on: the motor shaft by default (US Digital
E8P on the Faulhaber 2232, paper Table 1), so one count is 2π/(C·Q·N) rad at
the load — ×N (14) finer than a load-side encoder, but it sees the motor side
of the backlash.  Counting is relative to the power-on position (angle 0).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class EncoderReading(NamedTuple):
    """counts: (n,) int32 counts since power-on; angle: (n,) rad, the load angle
    the controller infers from them (counts · 2π/(C·Q) / N on the motor side)."""

    counts: jnp.ndarray
    angle: jnp.ndarray


def encoder_counts(shaft_angle, counts_per_rev, noise_counts=None, key=None):
    """floor(θ_shaft · C·Q/2π + ε), ε ~ N(0, noise_counts²) when ``key`` is given.

    shaft_angle (n,) rad; counts_per_rev (n,) = C·Q.  Returns (n,) int32.
    """
    x = shaft_angle * counts_per_rev / (2.0 * jnp.pi)
    if key is not None:
        if noise_counts is None:
            raise ValueError("noise_counts is required with a key")
        x = x + noise_counts * jax.random.normal(key, x.shape, dtype=x.dtype)
    return jnp.floor(x).astype(jnp.int32)


def encoder_reading(model, state, key=None) -> EncoderReading:
    """Encoder counts and the inferred load angle for a :class:`PlantState`.

    ``model`` is a :class:`~gimbal_jax.model.plant.PlantModel`: it says per
    joint whether the encoder sits on the motor (``encoder_on_motor`` = 1) or
    the load, its C·Q and its noise (counts, SD; used only when ``key`` is
    given — pass ``None`` for the ideal quantiser).
    """
    on_motor = model.encoder_on_motor > 0.5
    shaft = jnp.where(on_motor, state.theta, state.q)
    counts = encoder_counts(shaft, model.encoder_counts_per_rev, model.encoder_noise_counts, key)
    per_count = 2.0 * jnp.pi / model.encoder_counts_per_rev
    reduction = jnp.where(on_motor, model.gear_ratio, 1.0)
    angle = counts.astype(state.q.dtype) * per_count / reduction
    return EncoderReading(counts, angle)
