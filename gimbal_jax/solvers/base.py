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

An iterative solver also names the pieces its ``solve`` is made of, so that
``solve`` is exactly sanitise → ``init`` → :func:`common.iterate` (``step``
while ``error(state) > tolerance(params)``, at most ``max_iterations``) →
``finish`` (:func:`common.iterative_solver` builds that ``solve``); the test
suite replays it as a Python loop of ``init`` and ``step``:

* ``error(state) -> ()`` rad, the error the stopping rule watches
* ``tolerance(params) -> ()`` rad
* ``finish(problem, finite, run, params) -> SolveResult`` from a :class:`common.Run`

The states are NamedTuples.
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


#: The slots of ``SolveResult.stage_iterations``, by kind of stage.  A solver counts
#: each of its stages in the slot of its kind and leaves the other slots 0:
#: geometric = FABRIK / CCD iterations (the analytic solver's one evaluation),
#: population = DE / PSO / GA generations, lm = Levenberg–Marquardt steps (DLS,
#: the hybrid's polish).  The hybrid fills all three.
STAGES = ("geometric", "population", "lm")
GEOMETRIC, POPULATION, LM = range(len(STAGES))


def stage_counts(geometric=0, population=0, lm=0) -> jnp.ndarray:
    """``SolveResult.stage_iterations`` from per-stage counts: (3,) int32."""
    return jnp.stack([jnp.asarray(c, jnp.int32) for c in (geometric, population, lm)])


class SolveResult(NamedTuple):
    """What every solver returns for one target.

    q:           (n,) rad, joint angles, always finite and inside the limits
    error:       () rad, final pointing error
    iterations:  () int32, total iterations over all stages: ``sum(stage_iterations)``.
                 For a single-stage solver, its iterations (generations) until the
                 error first fell below tolerance (the budget if it never did); for
                 the hybrid, FABRIK iterations + DE generations + polish steps.
    history:     (max_iterations,) rad, best error after each iteration (of the
                 solver's main stage: for the hybrid, DE generations)
    evaluations: () int32, objective / FK evaluations spent, all stages
    status:      () int32, a :class:`gimbal_jax.status.Status` code
    stage_iterations: (3,) int32, iterations per stage in the slots of
                 :data:`STAGES` (geometric, population, lm); fixed shape, so it
                 vmaps and scans like the other fields
    """

    q: jnp.ndarray
    error: jnp.ndarray
    iterations: jnp.ndarray
    history: jnp.ndarray
    evaluations: jnp.ndarray
    status: jnp.ndarray
    stage_iterations: jnp.ndarray


class Solver(NamedTuple):
    """A registered solver: pure functions plus its static configuration.

    name:           registry name
    static:         hashable tuple of the static configuration (cache key)
    max_iterations: length of ``SolveResult.history``
    default_params: () -> params pytree of arrays
    init, step, solve: see module docstring
    error, tolerance, finish: the pieces of an iterative ``solve`` (module
                    docstring); None for a closed-form solver (``analytic``)
    """

    name: str
    static: tuple
    max_iterations: int
    default_params: Callable[[], Any]
    init: Callable
    step: Callable
    solve: Callable
    error: Callable | None = None
    tolerance: Callable | None = None
    finish: Callable | None = None

    @property
    def key(self) -> tuple:
        return (self.name,) + self.static
