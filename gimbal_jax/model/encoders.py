"""The plant's incremental encoder as the loop reads it (components/sensors.py).

An encoder of C cycles per revolution decoded ×Q (quadrature) gives C·Q counts
per revolution of the shaft it sits on: the motor shaft by default (US Digital
E8P on the Faulhaber 2232, paper Table 1), so one count is 2π/(C·Q·N) rad at
the load — ×N (14) finer than a load-side encoder, but it sees the motor side
of the backlash.  Counting is relative to the power-on position (angle 0); the
angle is reconstructed at mid-count (no half-count bias).
"""
from __future__ import annotations

import jax.numpy as jnp

from ..components.sensors import (EncoderReading, counts_to_angle, eccentric_shaft,
                                  encoder_counts)
from .static import is_zero

__all__ = ["EncoderReading", "encoder_reading"]


def encoder_reading(model, state, normals=None) -> EncoderReading:
    """Counts (n,) (whole numbers as floats) and the load angle (n,) rad the controller
    infers from them, for a :class:`~gimbal_jax.model.plant.PlantState`.

    ``model`` is a :class:`~gimbal_jax.model.plant.PlantModel`: it says per joint
    whether the encoder sits on the motor (``encoder_on_motor`` = 1) or the load, its
    C·Q and its count noise (SD), applied with ``normals`` (n,) standard-normal draws
    (``None``: the ideal quantiser), and its eccentricity e: the code wheel reads
    θ + e sin θ of its shaft angle θ (a once-per-revolution integral nonlinearity).
    """
    on_motor = model.encoder_on_motor > 0.5
    shaft = jnp.where(on_motor, state.theta, state.q)
    if not is_zero(model.encoder_eccentricity):   # integral nonlinearity, once per turn
        shaft = eccentric_shaft(shaft, model.encoder_eccentricity, jnp)
    counts = encoder_counts(shaft, model.encoder_counts_per_rev, model.encoder_noise_counts,
                            normals, jnp)
    reduction = jnp.where(on_motor, model.gear_ratio, 1.0)
    return EncoderReading(counts, counts_to_angle(counts, model.encoder_counts_per_rev,
                                                  reduction, jnp))
