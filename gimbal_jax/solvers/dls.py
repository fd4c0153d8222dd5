"""Damped least squares with adaptive damping (Levenberg–Marquardt on the LOS residual).

The Jacobian-based family the paper's discussion compares against (§3, [11]).
Uses ``least_squares.lm_step``: (JᵀJ + λ(diag JᵀJ + εI)) δ = −Jᵀr, λ adapted
per step (×0.3 accepted, ×10 rejected), steps clamped to the limits.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp

from ..model.geometry import pointing_error
from .base import Problem, Solver, SolveResult, stage_counts
from .common import Run, iterative_solver
from .common import finish as finish_result
from .least_squares import lm_step


class DLSParams(NamedTuple):
    tol: jnp.ndarray      #: () rad
    lambda0: jnp.ndarray  #: () initial damping


class DLSState(NamedTuple):
    q: jnp.ndarray       #: (n,) rad
    error: jnp.ndarray   #: () rad, pointing error of q
    lam: jnp.ndarray     #: () current damping λ


@functools.lru_cache(maxsize=None)
def make_dls(max_iterations: int = 20) -> Solver:

    def default_params():
        return DLSParams(jnp.asarray(1e-4), jnp.asarray(1e-2))

    def init(problem, key, params) -> DLSState:
        q = problem.q_prev
        return DLSState(q, pointing_error(problem.chain, q, problem.target),
                        params.lambda0.astype(q.dtype))

    def step(problem, s, params) -> DLSState:
        q, err, lam, _ = lm_step(problem.chain, problem.target, *s)
        return DLSState(q, err, lam)

    def finish(problem: Problem, finite, run: Run, params) -> SolveResult:
        return finish_result(problem, finite, run.state.q, run.error,
                             stage_counts(lm=run.iterations), run.history,
                             run.iterations * (problem.chain.n_joints + 1), params.tol)

    return iterative_solver("dls", (max_iterations,), max_iterations, default_params, init,
                            step, lambda s: s.error, lambda p: p.tol, finish)
