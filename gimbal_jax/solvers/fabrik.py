"""FABRIK adapted to revolute joints (Aristidou & Lasenby 2011; paper §2.2.1, Alg. 1 l.4–12).

The chain's points are the joint origins J_1…J_n, the camera centre C and an
LOS link end E = C + d·LOS, with d = |T − C| (the "LOS link reaching to the
target").  One iteration:

1. *Forward reaching* (Alg. 1 l.6–7): E' = T, then from the end towards the
   base each point is placed at its link length from the next one,
   P'_k = P'_{k+1} + L_k (P_k − P'_{k+1}) / |P_k − P'_{k+1}|.
2. *Backward reaching* with hinge constraints (Alg. 1 l.9–11): the base stays
   fixed; for each joint i from the base outwards, the downstream rigid body is
   turned about the joint axis so that its points best meet their
   forward-reached positions — the new positions projected onto the plane ⊥
   the joint axis, i.e. the least-squares hinge angle (``hinge.hinge_angle``).
   The angle update is scaled by a per-joint gain (``FabrikParams.joint_gain``, 1 by
   default; the paper's inertia-weighted variant would set gains ∝ 1/inertia),
   and the joint limits are applied after the update.

Joint positions are converted back to angles through the hinge angles, so the
result is exactly a configuration of the chain.  Stops when the pointing error
is ≤ tol (1e-4 rad) or after ``max_iterations`` (15, paper Table 1).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp

from ..model.chain import Chain
from ..model.geometry import forward, pointing_error
from .base import Problem, Solver, SolveResult, stage_counts
from .common import Run, iterative_solver
from .common import finish as finish_result
from .hinge import hinge_angle, world_axes


class FabrikParams(NamedTuple):
    tol: jnp.ndarray         #: () rad, pointing-error tolerance
    joint_gain: jnp.ndarray  #: () or (n,), fraction of each hinge update applied


def _points(pose, d: jnp.ndarray):
    """The chain's points (n + 2, 3): joint origins, camera centre, LOS link end."""
    end = pose.camera + d * pose.los
    return jnp.concatenate([pose.joint_positions, pose.camera[None], end[None]], axis=0)


def fabrik_sweep(chain: Chain, q: jnp.ndarray, target: jnp.ndarray,
                 gain: jnp.ndarray) -> jnp.ndarray:
    """One forward + backward reaching iteration; q (n,) rad → q (n,) rad."""
    n = chain.n_joints
    pose = forward(chain, q)
    d = jnp.linalg.norm(target - pose.camera)
    pts = _points(pose, d)                              # (n + 2, 3)
    lengths = jnp.linalg.norm(pts[1:] - pts[:-1], axis=-1)
    # 1. forward reaching, end → base (Alg. 1 l.6–7)
    reached = [target]
    for k in range(n, -1, -1):
        nxt = reached[0]
        u = pts[k] - nxt
        u = u / jnp.maximum(jnp.linalg.norm(u), 1e-30)
        reached.insert(0, nxt + lengths[k] * u)
    reached = jnp.stack(reached)                        # (n + 2, 3)
    # 2. backward reaching with hinge projection, base → end (Alg. 1 l.9–11)
    gain = jnp.broadcast_to(gain, (n,))
    lo, hi = chain.limits[:, 0], chain.limits[:, 1]
    for i in range(n):
        if i:   # joint i-1 moved: the downstream points with it (joint 0 uses the above)
            pose = forward(chain, q)
            pts = _points(pose, d)
        axis = world_axes(pose.joint_rotations, chain.axes)[i]
        delta = hinge_angle(axis, pts[i], pts[i + 1:], reached[i + 1:])
        q = q.at[i].set(jnp.clip(q[i] + gain[i] * delta, lo[i], hi[i]).astype(q.dtype))
    return q


class FabrikState(NamedTuple):
    q: jnp.ndarray      #: (n,) rad
    error: jnp.ndarray  #: () rad, pointing error of q


def fabrik_state(chain: Chain, q: jnp.ndarray, target: jnp.ndarray) -> FabrikState:
    return FabrikState(q, pointing_error(chain, q, target))


@functools.lru_cache(maxsize=None)
def make_fabrik(max_iterations: int = 15) -> Solver:
    """FABRIK solver; ``max_iterations`` static (paper Table 1: 15)."""

    def default_params():
        return FabrikParams(tol=jnp.asarray(1e-4), joint_gain=jnp.asarray(1.0))

    def init(problem: Problem, key, params) -> FabrikState:
        return fabrik_state(problem.chain, problem.q_prev, problem.target)

    def step(problem: Problem, state, params) -> FabrikState:
        q = fabrik_sweep(problem.chain, state.q, problem.target, params.joint_gain)
        return fabrik_state(problem.chain, q, problem.target)

    def finish(problem: Problem, finite, run: Run, params) -> SolveResult:
        evals = run.iterations * (problem.chain.n_joints + 1)
        return finish_result(problem, finite, run.state.q, run.error,
                             stage_counts(geometric=run.iterations), run.history, evals,
                             params.tol)

    return iterative_solver("fabrik", (max_iterations,), max_iterations, default_params, init,
                            step, lambda s: s.error, lambda p: p.tol, finish)
