"""Forward kinematics, line of sight, pointing error, Jacobian, joint limits, roll.

One implementation of the kinematics, used by every solver, the simulation and
the reports (its NumPy twin lives in ``gimbal_jax.runtime.kinematics``).
All functions act on one configuration; ``vmap`` them for batches.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .chain import Chain


def rotation(axis: jnp.ndarray, angle: jnp.ndarray) -> jnp.ndarray:
    """Rotation matrix (3, 3) about unit ``axis`` (3,) by ``angle`` rad (Rodrigues)."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = jnp.cos(angle), jnp.sin(angle)
    C = 1.0 - c
    return jnp.stack([
        jnp.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s]),
        jnp.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s]),
        jnp.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C]),
    ])


class Pose(NamedTuple):
    """Result of forward kinematics for one configuration.

    joint_positions: (n, 3) m, origin of each joint in the base frame
    joint_rotations: (n, 3, 3) frame of each joint after its rotation, base frame
    camera:          (3,) m, camera centre, base frame
    los:             (3,) unit line of sight, base frame
    rotation:        (3, 3) camera (last joint) frame in the base frame
    """

    joint_positions: jnp.ndarray
    joint_rotations: jnp.ndarray
    camera: jnp.ndarray
    los: jnp.ndarray
    rotation: jnp.ndarray


def forward(chain: Chain, q: jnp.ndarray) -> Pose:
    """Forward kinematics: T = Π_i Trans(origin_i) · Rot(axis_i, q_i).  q: (n,) rad."""
    R = jnp.eye(3, dtype=chain.origins.dtype)
    p = jnp.zeros(3, dtype=chain.origins.dtype)
    positions, rotations = [], []
    for i in range(chain.n_joints):  # n is static and small: unrolled
        p = p + R @ chain.origins[i]
        R = R @ rotation(chain.axes[i], q[i])
        positions.append(p)
        rotations.append(R)
    camera = p + R @ chain.cam_origin
    return Pose(jnp.stack(positions), jnp.stack(rotations), camera, R @ chain.cam_los, R)


def camera_ray(chain: Chain, q: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(camera centre (3,) m, unit LOS (3,)) in the base frame."""
    pose = forward(chain, q)
    return pose.camera, pose.los


def angle_between(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Angle (rad) between vectors a and b (..., 3): atan2(|a×b|, a·b), exact near 0."""
    cross = jnp.linalg.norm(jnp.cross(a, b), axis=-1)
    return jnp.arctan2(cross, jnp.sum(a * b, axis=-1))


def pointing_error(chain: Chain, q: jnp.ndarray, target: jnp.ndarray) -> jnp.ndarray:
    """Angle (rad) between the LOS and the camera→target vector. target: (3,) m."""
    camera, los = camera_ray(chain, q)
    return angle_between(los, target - camera)


def los_jacobian(chain: Chain, q: jnp.ndarray) -> jnp.ndarray:
    """d LOS / d q, (3, n), by forward-mode autodiff."""
    return jax.jacfwd(lambda qq: camera_ray(chain, qq)[1])(q)


def clamp_to_limits(chain: Chain, q: jnp.ndarray) -> jnp.ndarray:
    """q clipped into [lo, hi] per joint."""
    return jnp.clip(q, chain.limits[:, 0], chain.limits[:, 1])


def within_limits(chain: Chain, q: jnp.ndarray, tol: float = 0.0) -> jnp.ndarray:
    """True where every joint lies in [lo - tol, hi + tol]."""
    return jnp.all((q >= chain.limits[:, 0] - tol) & (q <= chain.limits[:, 1] + tol))


def limit_margin(chain: Chain, q: jnp.ndarray) -> jnp.ndarray:
    """(n,) rad distance to the nearest limit (negative outside)."""
    return jnp.minimum(q - chain.limits[:, 0], chain.limits[:, 1] - q)


def roll_error(chain: Chain, q: jnp.ndarray,
               world_up: jnp.ndarray | None = None) -> jnp.ndarray:
    """Signed roll (rad) of the image about the LOS relative to the horizon.

    Zero when the camera's ``up`` lies in the plane spanned by the LOS and
    ``world_up`` (default base +z) on the side of ``world_up``.  Meaningful for
    three-axis chains; a two-axis gimbal cannot control it.
    """
    pose = forward(chain, q)
    los = pose.los
    up = pose.rotation @ chain.cam_up
    wu = jnp.array([0.0, 0.0, 1.0], dtype=los.dtype) if world_up is None else world_up
    ref = wu - jnp.dot(wu, los) * los  # world up projected ⊥ LOS
    return jnp.arctan2(jnp.dot(jnp.cross(ref, up), los), jnp.dot(ref, up))
