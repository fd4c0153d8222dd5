"""One protocol for the NumPy solvers: the twin of ``solvers/base.py`` and ``solvers/common.py``.

A NumPy solver is a :class:`NumpySolver`, a NamedTuple of plain functions closed over
its parameters by a factory (``fabrik.make_fabrik``, ``de.make_de``,
``hybrid.make_hybrid``), as on the JAX side:

* ``init(problem) -> state``
* ``step(problem, state) -> state``     (one iteration / generation)
* ``error(state) -> float`` rad, the error the stopping rule watches
* ``finish(problem, run) -> Result``    from a :class:`Run`

and :func:`solve` is ``init`` → :func:`iterate` (``step`` while ``error(state) >
tolerance``, at most ``max_iterations`` times) → ``finish``, the order of
``solvers.common.iterative_solver``.  Sanitising the inputs and the status code are
the caller's (``solver.RuntimeSolver``), one copy for every solver.

Iterations are counted as the JAX solvers count them (``solvers/base.py``):
``Result.stages`` holds the iterations per stage in the slots of :data:`STAGES`
(geometric: FABRIK iterations; population: DE generations; lm: polish steps), each
counted until its error first fell to its tolerance (the budget if it never did),
and a solve's ``iterations`` is their sum.
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import numpy as np

from ..components.stall import stall_update
from .kinematics import FastChain

__all__ = ["GEOMETRIC", "LM", "NumpySolver", "POPULATION", "Problem", "Result", "Run",
           "STAGES", "iterate", "solve", "stage_counts"]

#: the slots of ``Result.stages``, by kind of stage: those of ``solvers.base.STAGES``
#: (a test checks they are equal; this module cannot import the JAX side)
STAGES = ("geometric", "population", "lm")
GEOMETRIC, POPULATION, LM = range(len(STAGES))


def stage_counts(geometric: int = 0, population: int = 0, lm: int = 0) -> tuple:
    """``Result.stages`` from per-stage counts (the twin of ``solvers.base.stage_counts``)."""
    return (int(geometric), int(population), int(lm))


class Problem(NamedTuple):
    """One IK problem, inputs already sanitised (``RuntimeSolver.sanitize``).

    fc:     the kinematic chain (closed-form NumPy fast paths)
    target: 3-tuple of floats, m, base frame
    q_prev: list of n floats, rad, inside the limits (warm start / tracking)
    rng:    the solver's generator (the stochastic stages draw from it)
    """

    fc: FastChain
    target: tuple
    q_prev: list
    rng: np.random.Generator


class Run(NamedTuple):
    """What :func:`iterate` hands back.

    state:      the solver's state after the last step
    error:      rad, ``error(state)``
    iterations: steps run (until the error first fell to tolerance or the stall rule
                stopped the loop, the budget if neither)
    """

    state: Any
    error: float
    iterations: int


class Result(NamedTuple):
    """What ``finish`` returns (before the caller's clamp and status).

    q:           list of n floats, rad (the caller clamps it into the limits)
    error:       rad, pointing error of q
    stages:      3-tuple of ints, iterations per stage in the slots of :data:`STAGES`
    evaluations: FK / objective evaluations spent, all stages
    """

    q: list
    error: float
    stages: tuple
    evaluations: int


class NumpySolver(NamedTuple):
    """A NumPy solver: plain functions closed over its parameters (module docstring).

    name:           the artifact's solver name
    max_iterations: budget of the stepped stage (FABRIK iterations, DE generations)
    tolerance:      rad, the stepped stage stops once ``error(state)`` ≤ this
    deterministic:  False when a stage draws random numbers (self-test slack)
    stall:          None, or (k, stall_tol rad): the stall rule of :func:`iterate`
    """

    name: str
    max_iterations: int
    tolerance: float
    init: Callable
    step: Callable
    error: Callable
    finish: Callable
    deterministic: bool
    stall: tuple | None = None


def iterate(step: Callable, error: Callable, problem: Problem, state, tol: float,
            max_iterations: int, stall: tuple | None = None) -> Run:
    """``state = step(problem, state)`` while ``error(state) > tol``, at most
    ``max_iterations`` times: the one loop of every NumPy solver (the twin of
    ``solvers.common.iterate``; a NaN error stops it, as ``NaN > tol`` is false).

    stall: None, or (k, stall_tol rad) with k ≥ 1: also stop once the error has gone k
    steps without improving by more than stall_tol (``components/stall.py``)."""
    err = error(state)
    it = 0
    k, stall_tol = stall if stall else (0, 0.0)
    ref, count = err, 0
    while it < max_iterations and err > tol and not (k and count >= k):
        state = step(problem, state)
        err = error(state)
        it += 1
        if k:
            ref, count = stall_update(ref, count, err, stall_tol, np)
    return Run(state, err, it)


def solve(solver: NumpySolver, problem: Problem) -> Result:
    """``init`` → :func:`iterate` of ``step`` (with the solver's stall rule) → ``finish``."""
    state = solver.init(problem)
    run = iterate(solver.step, solver.error, problem, state, solver.tolerance,
                  solver.max_iterations, solver.stall)
    return solver.finish(problem, run)
