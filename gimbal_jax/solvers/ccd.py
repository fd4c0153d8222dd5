"""Cyclic coordinate descent (Wang & Chen 1991), the geometric family of the paper's §3.

One iteration visits the joints from the camera end to the base; each joint is
turned about its axis so that the LOS end point E = C + d·LOS (d = |T − C|)
swings onto the target (``hinge.hinge_angle`` with one point), then clamped to
its limits.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp

from ..model.geometry import forward, pointing_error
from .base import Problem, Solver, SolveResult, stage_counts
from .common import Run, iterative_solver
from .common import finish as finish_result
from .hinge import hinge_angle, world_axes


class CCDParams(NamedTuple):
    tol: jnp.ndarray   #: () rad


def ccd_sweep(chain, q, target):
    lo, hi = chain.limits[:, 0], chain.limits[:, 1]
    for i in reversed(range(chain.n_joints)):
        pose = forward(chain, q)
        d = jnp.linalg.norm(target - pose.camera)
        end = pose.camera + d * pose.los
        axis = world_axes(pose.joint_rotations, chain.axes)[i]
        delta = hinge_angle(axis, pose.joint_positions[i], end[None], target[None])
        q = q.at[i].set(jnp.clip(q[i] + delta, lo[i], hi[i]))
    return q


class CCDState(NamedTuple):
    q: jnp.ndarray      #: (n,) rad
    error: jnp.ndarray  #: () rad, pointing error of q


@functools.lru_cache(maxsize=None)
def make_ccd(max_iterations: int = 15) -> Solver:

    def default_params():
        return CCDParams(jnp.asarray(1e-4))

    def init(problem, key, params) -> CCDState:
        return CCDState(problem.q_prev,
                        pointing_error(problem.chain, problem.q_prev, problem.target))

    def step(problem, state, params) -> CCDState:
        q = ccd_sweep(problem.chain, state.q, problem.target)
        return CCDState(q, pointing_error(problem.chain, q, problem.target))

    def finish(problem: Problem, finite, run: Run, params) -> SolveResult:
        return finish_result(problem, finite, run.state.q, run.error,
                             stage_counts(geometric=run.iterations), run.history,
                             run.iterations * problem.chain.n_joints, params.tol)

    return iterative_solver("ccd", (max_iterations,), max_iterations, default_params, init,
                            step, lambda s: s.error, lambda p: p.tol, finish)
