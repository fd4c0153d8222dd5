"""Rotations about one revolute joint that best align points (geometric solvers)."""
from __future__ import annotations

import jax.numpy as jnp


def hinge_angle(axis: jnp.ndarray, pivot: jnp.ndarray, points: jnp.ndarray,
                goals: jnp.ndarray) -> jnp.ndarray:
    """Angle (rad) about ``axis`` through ``pivot`` that best moves points onto goals.

    Projects each pivot→point and pivot→goal vector onto the plane ⊥ axis (the
    hinge constraint) and returns the least-squares rotation
    atan2(Σ a·(v⊥ × w⊥), Σ v⊥·w⊥); points/goals: (k, 3).
    """
    v = points - pivot
    w = goals - pivot
    v = v - (v @ axis)[:, None] * axis
    w = w - (w @ axis)[:, None] * axis
    s = jnp.sum(jnp.cross(v, w) @ axis)
    c = jnp.sum(v * w)
    return jnp.arctan2(s, c)


def world_axes(joint_rotations: jnp.ndarray, axes: jnp.ndarray) -> jnp.ndarray:
    """Joint axes in the base frame, (n, 3): R_i a_i (= R_{i-1} a_i, a_i is fixed by Rot)."""
    return jnp.einsum("nij,nj->ni", joint_rotations, axes)
