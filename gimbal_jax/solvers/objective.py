"""The objective shared by the population methods (paper §2.1).

f(q) = e(q) + w_motion · Σ_i I_i (q_i − q_prev,i)²          (inertia-weighted motion ~ energy)
            + w_smooth · max_i (q_i − q_prev,i)²               (peak joint step ~ smoothness)
            + w_limit  · Σ_i relu(m0 − margin_i(q))²           (joint-limit margin)
            + w_roll   · |roll(q)|                             (three-axis chains)

with e(q) the pointing error (rad, atan2 form).  All weights default to 0: the
paper's objective is the pointing error alone.  Convergence (iterations to
tolerance) is always judged on e(q), never on f.
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from ..model.chain import Chain
from ..model.geometry import (angle_between, camera_ray, limit_margin, pointing_error_soa,
                              roll_error, roll_error_soa)


class Weights(NamedTuple):
    """Objective weights (arrays, vmappable).

    motion: () 1/rad², times the per-joint ``inertia`` () or (n,) (relative units)
    smooth: () 1/rad²;  limit: () 1/rad², margin ``margin`` () rad;  roll: () 1
    """

    motion: jnp.ndarray
    smooth: jnp.ndarray
    limit: jnp.ndarray
    margin: jnp.ndarray
    roll: jnp.ndarray
    inertia: jnp.ndarray


def default_weights(n_joints: int, dtype=None) -> Weights:
    z = jnp.zeros((), dtype)
    return Weights(motion=z, smooth=z, limit=z, margin=jnp.asarray(jnp.deg2rad(5.0), dtype),
                   roll=z, inertia=jnp.ones((), dtype))


def objective(chain: Chain, q: jnp.ndarray, target: jnp.ndarray, q_prev: jnp.ndarray,
              w: Weights) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(f, e) for q (..., n): total objective and pointing error (rad), shape (...)."""
    camera, los = camera_ray(chain, q)
    e = angle_between(los, target - camera)
    dq = q - q_prev
    f = (e + w.motion * jnp.sum(w.inertia * dq * dq, axis=-1)
         + w.smooth * jnp.max(dq * dq, axis=-1))
    f = f + w.limit * jnp.sum(jnp.maximum(w.margin - limit_margin(chain, q), 0.0) ** 2,
                              axis=-1)
    if chain.n_joints >= 3:  # a two-axis gimbal cannot control roll
        f = f + w.roll * jnp.abs(roll_error(chain, q))
    return f, e


def population_objective(chain: Chain, x: jnp.ndarray, target: jnp.ndarray,
                         q_prev: jnp.ndarray, w: Weights):
    """(f, e), each (P,), for a population laid out joint-major, x (n, P).

    Structure of arrays: every term is elementwise over P (see
    ``geometry.pointing_error_soa``, ``geometry.roll_error_soa``).
    """
    n = chain.n_joints
    e = pointing_error_soa(chain, [x[i] for i in range(n)], target)

    def weighted(e):
        dq = x - q_prev[:, None]
        f = (e + w.motion * jnp.sum(jnp.broadcast_to(w.inertia, (n,))[:, None] * dq * dq,
                                    axis=0)
             + w.smooth * jnp.max(dq * dq, axis=0))
        margin = jnp.minimum(x - chain.limits[:, :1], chain.limits[:, 1:] - x)
        f = f + w.limit * jnp.sum(jnp.maximum(w.margin - margin, 0.0) ** 2, axis=0)
        if n >= 3:  # a two-axis gimbal cannot control roll
            f = f + w.roll * jnp.abs(roll_error_soa(chain, [x[i] for i in range(n)]))
        return f

    # The paper's objective (every weight 0) is e itself — exactly: each term is 0·(finite
    # ≥ 0) = +0 — so skip the terms then (a real branch when the weights are shared by
    # the batch; under a batched predicate both sides run and the lane picks one).
    pointing_only = ((w.motion == 0) & (w.smooth == 0) & (w.limit == 0)
                     & ((w.roll == 0) | (n < 3)))
    dtype = jax.eval_shape(weighted, e).dtype   # e's, or wider where a weight is
    return jax.lax.cond(pointing_only, lambda e: e.astype(dtype), weighted, e), e
