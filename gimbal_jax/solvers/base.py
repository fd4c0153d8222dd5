"""One protocol for every IK solver (optax/evosax style).

A solver is a :class:`Solver` — a NamedTuple of pure functions closed over its
*static* configuration (population size, iterations: Python ints) by a factory.
Its *continuous* parameters (F, CR, tolerance, weights, …) are a pytree of
arrays passed at call time, so ``jax.vmap`` over targets and over parameter
values works in one call.  Functions act on one target; batching is a vmap at
the edge (:func:`gimbal_jax.solvers.batch.solve_batch`).

* ``init(problem, key, params) -> state``
* ``step(problem, state, params) -> state``   (one iteration / generation)
* ``solve(problem, key, params) -> SolveResult``  (to tolerance or budget)
"""
from __future__ import annotations

from typing import Any, Callable, NamedTuple

import jax.numpy as jnp

from ..model.chain import Chain


class Problem(NamedTuple):
    """One IK problem.

    chain:  the kinematic model
    target: (3,) m, base frame
    q_prev: (n,) rad, previous solution (warm start / tracking); zeros if none
    """

    chain: Chain
    target: jnp.ndarray
    q_prev: jnp.ndarray


class SolveResult(NamedTuple):
    """What every solver returns for one target.

    q:           (n,) rad, joint angles, always finite and inside the limits
    error:       () rad, final pointing error
    iterations:  () int32, iterations (generations) until the error first fell
                 below tolerance (the budget if it never did)
    history:     (max_iterations,) rad, best error after each iteration
    evaluations: () int32, objective / FK evaluations spent
    status:      () int32, a :class:`gimbal_jax.status.Status` code
    """

    q: jnp.ndarray
    error: jnp.ndarray
    iterations: jnp.ndarray
    history: jnp.ndarray
    evaluations: jnp.ndarray
    status: jnp.ndarray


class Solver(NamedTuple):
    """A registered solver: pure functions plus its static configuration.

    name:           registry name
    static:         hashable tuple of the static configuration (cache key)
    max_iterations: length of ``SolveResult.history``
    default_params: () -> params pytree of arrays
    init, step, solve: see module docstring
    """

    name: str
    static: tuple
    max_iterations: int
    default_params: Callable[[], Any]
    init: Callable
    step: Callable
    solve: Callable

    @property
    def key(self) -> tuple:
        return (self.name,) + self.static
