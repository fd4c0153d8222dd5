"""The kinematic chain as a pytree of arrays (the "model" of MJX's step(model, data)).

Structure (the number of joints) is the static leading dimension of the arrays;
everything else is an array, so a batch of gimbal variants is a ``vmap``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

import jax.numpy as jnp


class Chain(NamedTuple):
    """A serial chain of revolute joints, outermost first (docs/conventions.md#kinematic-chain).

    origins:    (n, 3) m, joint i's origin in its parent's frame
    axes:       (n, 3) unit rotation axes, parent frame
    limits:     (n, 2) rad, [lo, hi] per joint
    cam_origin: (3,) m, camera centre in the last joint's frame
    cam_los:    (3,) unit line of sight, last joint's frame
    cam_up:     (3,) unit image-up direction, last joint's frame
    """

    origins: jnp.ndarray
    axes: jnp.ndarray
    limits: jnp.ndarray
    cam_origin: jnp.ndarray
    cam_los: jnp.ndarray
    cam_up: jnp.ndarray

    @property
    def n_joints(self) -> int:
        return self.origins.shape[-2]


def chain_from_config(gimbal, dtype=None) -> Chain:
    """Build a :class:`Chain` from a validated ``Gimbal`` config section.

    ``dtype`` defaults to JAX's default float (float32, or float64 under x64).
    """
    arr = lambda x: jnp.asarray(np.asarray(x, dtype=np.float64), dtype=dtype)
    return Chain(
        origins=arr([j.origin for j in gimbal.joints]),
        axes=arr([j.axis for j in gimbal.joints]),
        limits=arr(np.radians([j.limits_deg for j in gimbal.joints])),
        cam_origin=arr(gimbal.camera.origin),
        cam_los=arr(gimbal.camera.los),
        cam_up=arr(gimbal.camera.up),
    )


def chain_to_numpy(chain: Chain) -> dict[str, np.ndarray]:
    """The chain's arrays as float64 NumPy (for the NumPy runtime and artifacts)."""
    return {k: np.asarray(v, dtype=np.float64) for k, v in chain._asdict().items()}
