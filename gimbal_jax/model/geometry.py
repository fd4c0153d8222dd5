"""Forward kinematics, line of sight, pointing error, Jacobian, joint limits, roll.

One implementation of the kinematics, used by every solver, the simulation and
the reports (its NumPy twin lives in ``gimbal_jax.runtime.kinematics``).
All functions act on one configuration; ``vmap`` them for batches.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..components import polytrig
from .chain import Chain
from .static import diff, mul, total


# Rotations and products are written out component by component (3×3 as nested
# lists of arrays): every operation is then elementwise, so XLA fuses a whole
# population's kinematics into one loop instead of many tiny batched matmuls
# (measured ~15× faster on CPU), and q may carry any leading batch shape.

def _rot_components(axis, c, s):
    """Rodrigues: R = cI + s[a]× + (1 − c) a aᵀ as a nested 3×3 list.  Products with
    axis components known to be 0 or 1 at trace time are dropped (model/static.py):
    a coordinate axis costs a third of the arithmetic, with the same values."""
    x, y, z = axis[0], axis[1], axis[2]
    C = 1.0 - c
    sq = lambda u, v: mul(mul(u, v), C)
    return [[total([c, sq(x, x)]), diff(sq(x, y), mul(z, s)), total([sq(x, z), mul(y, s)])],
            [total([sq(y, x), mul(z, s)]), total([c, sq(y, y)]), diff(sq(y, z), mul(x, s))],
            [diff(sq(z, x), mul(y, s)), total([sq(z, y), mul(x, s)]), total([c, sq(z, z)])]]


def _mm(A, B):
    return [[total(mul(A[i][k], B[k][j]) for k in range(3)) for j in range(3)]
            for i in range(3)]


def _mv(A, v):
    return [total(mul(A[i][k], v[k]) for k in range(3)) for i in range(3)]


def _cross3(a, b):
    """a × b over component lists, known zeros dropped (static.py)."""
    return [diff(mul(a[1], b[2]), mul(a[2], b[1])), diff(mul(a[2], b[0]), mul(a[0], b[2])),
            diff(mul(a[0], b[1]), mul(a[1], b[0]))]


def _dot(a, b):
    """Σ_r a_r b_r over component lists, known zeros dropped (static.py)."""
    return total(mul(x, y) for x, y in zip(a, b))


def _vec(comps, shape):
    """Components (arrays, or numbers known at trace time) → (*shape, 3)."""
    return jnp.stack([jnp.broadcast_to(jnp.asarray(c), shape) for c in comps], axis=-1)


def _mat(A, shape):
    return jnp.stack([_vec(row, shape) for row in A], axis=-2)


def rotation(axis: jnp.ndarray, angle: jnp.ndarray) -> jnp.ndarray:
    """Rotation matrix (..., 3, 3) about unit ``axis`` (3,) by ``angle`` (...) rad (Rodrigues)."""
    angle = jnp.asarray(angle)
    return _mat(_rot_components(axis, jnp.cos(angle), jnp.sin(angle)), jnp.shape(angle))


class Pose(NamedTuple):
    """Result of forward kinematics (leading batch dims ``...`` follow q's).

    joint_positions: (..., n, 3) m, origin of each joint in the base frame
    joint_rotations: (..., n, 3, 3) frame of each joint after its rotation, base frame
    camera:          (..., 3) m, camera centre, base frame
    los:             (..., 3) unit line of sight, base frame
    rotation:        (..., 3, 3) camera (last joint) frame in the base frame
    """

    joint_positions: jnp.ndarray
    joint_rotations: jnp.ndarray
    camera: jnp.ndarray
    los: jnp.ndarray
    rotation: jnp.ndarray


def _libm_sincos(x):
    return jnp.sin(x), jnp.cos(x)


def _forward_components(chain: Chain, angles, sincos=_libm_sincos):
    """T = Π_i Trans(origin_i) · Rot(axis_i, q_i), as component lists.

    ``angles`` is a sequence of n arrays (one per joint, any common shape): the
    structure-of-arrays form that keeps every operation elementwise.  ``sincos``:
    x ↦ (sin x, cos x), libm's by default.
    """
    R = None
    p = None
    positions, rotations = [], []
    for i in range(chain.n_joints):  # n is static and small: unrolled
        o = [chain.origins[i, k] for k in range(3)]
        p = o if p is None else [total([a, b]) for a, b in zip(p, _mv(R, o))]
        s, c = sincos(angles[i])
        Ri = _rot_components(chain.axes[i], c, s)
        R = Ri if R is None else _mm(R, Ri)
        positions.append(p)
        rotations.append(R)
    c = [chain.cam_origin[k] for k in range(3)]
    l = [chain.cam_los[k] for k in range(3)]
    camera = [total([a, b]) for a, b in zip(p, _mv(R, c))]
    return positions, rotations, camera, _mv(R, l), R


def _poly_sincos(x):
    return polytrig.sincos(x, jnp)


def pointing_error_soa(chain: Chain, angles, target: jnp.ndarray, *,
                       fast_trig: bool = True) -> jnp.ndarray:
    """Pointing error (rad) for joint angles given per joint (n arrays of shape S).

    target: (3,) m, or a sequence of 3 arrays broadcastable to S.  Returns (S).
    This is the fast path for populations: lay them out (n, P), not (P, n).  Its
    sin and cos are polynomials (``components.polytrig``, within an ulp of libm's)
    that XLA vectorises: libm's scalar calls were most of a population
    evaluation's cost on CPU.  ``fast_trig=False``: libm's sin and cos (the
    population solvers report their final error so, independent of the fast path).
    """
    _, _, cam, los, _ = _forward_components(chain, angles,
                                            _poly_sincos if fast_trig else _libm_sincos)
    d = [target[k] - cam[k] for k in range(3)]
    cx = los[1] * d[2] - los[2] * d[1]
    cy = los[2] * d[0] - los[0] * d[2]
    cz = los[0] * d[1] - los[1] * d[0]
    dot = los[0] * d[0] + los[1] * d[1] + los[2] * d[2]
    return jnp.arctan2(jnp.sqrt(cx * cx + cy * cy + cz * cz), dot)  # atan2(|a×b|, a·b)


def roll_error_soa(chain: Chain, angles, *, fast_trig: bool = True) -> jnp.ndarray:
    """:func:`roll_error` (world up = base +z) for angles given per joint (n arrays of
    shape S), elementwise like :func:`pointing_error_soa` (whose forward kinematics XLA
    shares with this one's when both are evaluated).  Returns (S) rad."""
    _, _, _, los, R = _forward_components(chain, angles,
                                          _poly_sincos if fast_trig else _libm_sincos)
    up = _mv(R, [chain.cam_up[k] for k in range(3)])
    ref = [-(los[2] * los[0]), -(los[2] * los[1]), 1.0 - los[2] * los[2]]  # +z ⊥ LOS
    return jnp.arctan2(_dot(_cross3(ref, up), los), _dot(ref, up))


def forward(chain: Chain, q: jnp.ndarray) -> Pose:
    """Forward kinematics for q (..., n) rad; see :class:`Pose`."""
    positions, rotations, camera, los, R = _forward_components(
        chain, [q[..., i] for i in range(chain.n_joints)])
    dt = jnp.result_type(chain.origins.dtype, q.dtype)
    cast = lambda a: a.astype(dt)
    shape = q.shape[:-1]
    return Pose(cast(jnp.stack([_vec(p, shape) for p in positions], axis=-2)),
                cast(jnp.stack([_mat(r, shape) for r in rotations], axis=-3)),
                cast(_vec(camera, shape)), cast(_vec(los, shape)), cast(_mat(R, shape)))


def camera_ray(chain: Chain, q: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(camera centre (..., 3) m, unit LOS (..., 3)) in the base frame."""
    _, _, camera, los, _ = _forward_components(
        chain, [q[..., i] for i in range(chain.n_joints)])
    dt = jnp.result_type(chain.origins.dtype, q.dtype)
    shape = q.shape[:-1]
    return _vec(camera, shape).astype(dt), _vec(los, shape).astype(dt)


def angle_between(a: jnp.ndarray, b: jnp.ndarray) -> jnp.ndarray:
    """Angle (rad) between vectors a and b (..., 3): atan2(|a×b|, a·b), exact near 0."""
    cross = jnp.linalg.norm(jnp.cross(a, b), axis=-1)
    return jnp.arctan2(cross, jnp.sum(a * b, axis=-1))


def pointing_error(chain: Chain, q: jnp.ndarray, target: jnp.ndarray) -> jnp.ndarray:
    """Angle (rad) between the LOS and the camera→target vector. target: (3,) m."""
    camera, los = camera_ray(chain, q)
    return angle_between(los, target - camera)  # target (3,) or (..., 3)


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
