"""Damped least squares with adaptive damping (Levenberg–Marquardt on the LOS residual).

The Jacobian-based family the paper's discussion compares against (§3, [11]).
Uses ``least_squares.lm_step``: (JᵀJ + λ(diag JᵀJ + εI)) δ = −Jᵀr, λ adapted
per step (×0.3 accepted, ×10 rejected), steps clamped to the limits.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp

from .base import Problem, Solver, SolveResult, stage_counts
from .common import finish, iterate_to_tolerance, sanitize
from .least_squares import _error, lm_step


class DLSParams(NamedTuple):
    tol: jnp.ndarray      #: () rad
    lambda0: jnp.ndarray  #: () initial damping


@functools.lru_cache(maxsize=None)
def make_dls(max_iterations: int = 20) -> Solver:

    def default_params():
        return DLSParams(jnp.asarray(1e-4), jnp.asarray(1e-2))

    def init(problem, key, params):
        q = problem.q_prev
        return q, _error(problem.chain, q, problem.target), params.lambda0.astype(q.dtype)

    def step(problem, s, params):
        q, err, lam, _ = lm_step(problem.chain, problem.target, *s)
        return q, err, lam

    def solve(problem: Problem, key, params) -> SolveResult:
        problem, finite = sanitize(problem)
        s = init(problem, key, params)

        def body(s):
            s = step(problem, s, params)
            return s, s[1]

        (q, err, _), _, it, hist = iterate_to_tolerance(body, s, s[1], params.tol,
                                                        max_iterations)
        return finish(problem, finite, q, err, stage_counts(lm=it), hist,
                      it * (problem.chain.n_joints + 1),
                      params.tol)

    return Solver("dls", (max_iterations,), max_iterations, default_params, init, step, solve)
