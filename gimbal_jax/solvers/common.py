"""Pieces every iterative solver shares: input sanitising, the one iteration loop,
status, history."""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax
import jax.numpy as jnp

from ..components.stall import stall_update
from ..model.geometry import clamp_to_limits, pointing_error_soa
from ..status import Status
from .base import Problem, Solver, SolveResult


def sanitize(problem: Problem) -> tuple[Problem, jnp.ndarray]:
    """Replace a non-finite target / q_prev by safe values; return (problem, finite).

    A non-finite target becomes a point 1 m ahead of the first joint, so the lane
    computes finite numbers; its result is then marked INVALID by :func:`finish`.
    """
    chain = problem.chain
    dt = chain.origins.dtype
    finite = jnp.all(jnp.isfinite(problem.target))
    ahead = chain.origins[0] + jnp.array([1.0, 0.0, 0.0], dt)
    target = jnp.where(finite, problem.target, ahead).astype(dt)
    q_prev = jnp.where(jnp.isfinite(problem.q_prev), problem.q_prev, 0.0).astype(dt)
    q_prev = clamp_to_limits(chain, q_prev)
    return Problem(chain, target, q_prev), finite


def fill_history(history: jnp.ndarray, iterations_run: jnp.ndarray) -> jnp.ndarray:
    """Carry the last computed entry forward past an early exit (history (T,))."""
    idx = jnp.arange(history.shape[0])
    last = history[jnp.clip(iterations_run - 1, 0, history.shape[0] - 1)]
    return jnp.where(idx < iterations_run, history, last)


def finish(problem: Problem, finite: jnp.ndarray, q: jnp.ndarray, error: jnp.ndarray,
           stages: jnp.ndarray, history: jnp.ndarray, evaluations: jnp.ndarray,
           tol: jnp.ndarray) -> SolveResult:
    """Assemble a :class:`SolveResult` with the status code of the lane.

    stages: (3,) per-stage iteration counts (:func:`base.stage_counts`); the
    result's ``iterations`` is their sum.
    """
    chain = problem.chain
    q = clamp_to_limits(chain, q)
    at_limit = jnp.any((q <= chain.limits[:, 0] + 1e-6) | (q >= chain.limits[:, 1] - 1e-6))
    status = jnp.where(error <= tol, Status.OK,
                       jnp.where(at_limit, Status.CLAMPED, Status.NOT_CONVERGED))
    status = jnp.where(finite, status, Status.INVALID).astype(jnp.int32)
    q = jnp.where(finite, q, problem.q_prev)
    error = jnp.where(finite, error, jnp.asarray(jnp.pi, error.dtype))
    stages = jnp.asarray(stages, jnp.int32)
    return SolveResult(q=q, error=error, iterations=jnp.sum(stages).astype(jnp.int32),
                       history=history, evaluations=evaluations.astype(jnp.int32),
                       status=status, stage_iterations=stages)


def member_error(problem: Problem, q: jnp.ndarray) -> jnp.ndarray:
    """Pointing error (rad) of one member q (n,) with libm's sin and cos: what the
    population solvers report, so the reported error does not depend on the fast
    polynomial trig their populations are evaluated with (a few ulps apart)."""
    return pointing_error_soa(problem.chain, [q[i] for i in range(q.shape[0])],
                              problem.target, fast_trig=False)


def first_below(history: jnp.ndarray, tol: jnp.ndarray) -> jnp.ndarray:
    """1-based index of the first history entry ≤ tol (len(history) if none)."""
    hit = history <= tol
    return jnp.where(jnp.any(hit), jnp.argmax(hit) + 1, history.shape[0])


class Run(NamedTuple):
    """What :func:`iterate` hands back.

    state:      the solver's state after the last step
    error:      () rad, ``error(state)``
    iterations: () int32, steps run (until the error first fell to tolerance or
                the stall rule stopped the loop, the budget if neither)
    history:    (max_iterations,) rad, the error after each step, the last value
                carried forward past an early stop (:func:`fill_history`)
    """

    state: Any
    error: jnp.ndarray
    iterations: jnp.ndarray
    history: jnp.ndarray


def iterate(step: Callable, error: Callable, problem: Problem, state, params,
            tol: jnp.ndarray, max_iterations: int, stall: tuple | None = None) -> Run:
    """``state = step(problem, state, params)`` while ``error(state) > tol``, at most
    ``max_iterations`` times: the one loop of every iterative solver.

    stall: None, or (k, stall_tol rad) with k ≥ 1: also stop once the error has gone k
    steps without improving by more than stall_tol (``components/stall.py``, the one
    copy of the rule); None builds the loop without it, as before the rule existed.

    One ``lax.while_loop``.  Under vmap it runs while any lane is unfinished, and
    a finished lane's carry (its state included) is frozen, so every lane ends
    exactly where a loop over that lane alone would.
    """
    err0 = error(state)
    hist0 = jnp.full((max_iterations,), err0)
    if stall is not None:
        return _iterate_stall(step, error, problem, state, params, tol, max_iterations,
                              stall, err0, hist0)

    def cond(c):
        _, err, it, _ = c
        return (it < max_iterations) & (err > tol)

    def body(c):
        s, _, it, hist = c
        s = step(problem, s, params)
        err = error(s)
        return s, err, it + 1, hist.at[it].set(err)

    state, err, it, hist = jax.lax.while_loop(cond, body, (state, err0, jnp.int32(0), hist0))
    return Run(state, err, it, fill_history(hist, it))


def _iterate_stall(step, error, problem, state, params, tol, max_iterations, stall, err0,
                   hist0) -> Run:
    """:func:`iterate` with the stall rule (k, stall_tol): the carry holds its reference
    error and the steps since it last improved."""
    k, stall_tol = stall
    stall_tol = jnp.asarray(stall_tol, err0.dtype)

    def cond(c):
        _, err, it, _, _, count = c
        return (it < max_iterations) & (err > tol) & (count < k)

    def body(c):
        s, _, it, hist, ref, count = c
        s = step(problem, s, params)
        err = error(s)
        ref, count = stall_update(ref, count, err, stall_tol, jnp)
        return s, err, it + 1, hist.at[it].set(err), ref, count

    state, err, it, hist, _, _ = jax.lax.while_loop(
        cond, body, (state, err0, jnp.int32(0), hist0, err0, jnp.int32(0)))
    return Run(state, err, it, fill_history(hist, it))


def iterative_solver(name: str, static: tuple, max_iterations: int, default_params: Callable,
                     init: Callable, step: Callable, error: Callable, tolerance: Callable,
                     finish: Callable, stall: tuple | None = None) -> Solver:
    """A :class:`Solver` whose ``solve`` is sanitise → ``init`` → :func:`iterate` of
    ``step`` (with the stall rule ``stall``, see :func:`iterate`) →
    ``finish(problem, finite, run, params)``."""

    def solve(problem: Problem, key, params) -> SolveResult:
        problem, finite = sanitize(problem)
        state = init(problem, key, params)
        run = iterate(step, error, problem, state, params, tolerance(params), max_iterations,
                      stall)
        return finish(problem, finite, run, params)

    return Solver(name, static, max_iterations, default_params, init, step, solve,
                  error, tolerance, finish)
