"""NumPy twin of :func:`gimbal_jax.model.geometry.forward` (no JAX).

Same equations: T = Π_i Trans(origin_i) · Rot(axis_i, q_i), Rodrigues rotation;
the chain is a dict of NumPy arrays with the keys of
:class:`~gimbal_jax.model.chain.Chain` (``origins`` (n, 3), ``axes`` (n, 3),
``cam_origin`` (3,), ``cam_los`` (3,), …), as ``chain_to_numpy`` exports it.
"""
from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np

__all__ = ["Pose", "chain_arrays_from_config", "forward", "rotation"]


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about unit ``axis`` (3,) by ``angle`` rad (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array([
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ])


class Pose(NamedTuple):
    """joint_positions (n, 3) m; joint_rotations (n, 3, 3); camera (3,) m;
    los (3,) unit; rotation (3, 3) camera (last joint) frame — all base frame."""

    joint_positions: np.ndarray
    joint_rotations: np.ndarray
    camera: np.ndarray
    los: np.ndarray
    rotation: np.ndarray


def forward(chain: Mapping[str, np.ndarray], q: np.ndarray) -> Pose:
    """Forward kinematics: T = Π_i Trans(origin_i) · Rot(axis_i, q_i).  q: (n,) rad."""
    origins, axes = chain["origins"], chain["axes"]
    n = origins.shape[0]
    R = np.eye(3)
    p = np.zeros(3)
    positions = np.empty((n, 3))
    rotations = np.empty((n, 3, 3))
    for i in range(n):
        p = p + R @ origins[i]
        R = R @ rotation(axes[i], q[i])
        positions[i] = p
        rotations[i] = R
    camera = p + R @ chain["cam_origin"]
    return Pose(positions, rotations, camera, R @ chain["cam_los"], R)


def chain_arrays_from_config(gimbal) -> dict[str, np.ndarray]:
    """The chain dict (float64) from a validated ``Gimbal`` config section."""
    return {
        "origins": np.array([j.origin for j in gimbal.joints], dtype=np.float64),
        "axes": np.array([j.axis for j in gimbal.joints], dtype=np.float64),
        "limits": np.radians(np.array([j.limits_deg for j in gimbal.joints], dtype=np.float64)),
        "cam_origin": np.array(gimbal.camera.origin, dtype=np.float64),
        "cam_los": np.array(gimbal.camera.los, dtype=np.float64),
        "cam_up": np.array(gimbal.camera.up, dtype=np.float64),
    }
