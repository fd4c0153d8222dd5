"""Hybrid FABRIK → DE (paper §2.2.3, Algorithm 1), with an optional LM polish.

1. FABRIK from the previous solution to tolerance (≤ ``fabrik_iterations``).
2. The DE population is seeded (Alg. 1 l.2–3): member 0 the FABRIK solution,
   member 1 the previous solution (tracking), ``n_spread`` members drawn
   N(seed, spread²) per joint, the rest uniform inside the limits.
3. DE refines until the best pointing error ≤ tol or ``generations`` (or, with DE's
   stall rule on, ``stall_generations`` generations without improvement).
4. Optional (our improvement, off for the paper's version): ``polish_steps``
   Levenberg–Marquardt steps on the LOS residual from the DE best.

Every stage is counted: ``stage_iterations`` = (FABRIK iterations run until its
tolerance, DE generations until tol, polish steps until tol: 0 when DE already met
it), and ``iterations`` is their total, the figure set beside the paper's Table 3
(whose hybrid count, 12, may be DE generations alone: the text is ambiguous, so
reports show each stage beside the total).  ``history`` is per DE generation;
``evaluations`` covers all stages.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp

from ..model.geometry import clamp_to_limits
from .base import Problem, Solver, SolveResult, stage_counts
from .common import Run, first_below, iterate, iterative_solver, member_error
from .common import finish as finish_result
from .de import DEParams, DEState, _check, best_error, de_params, evaluate_population, make_de, \
    random_population, stall_static
from .fabrik import FabrikParams, make_fabrik
from .least_squares import lm_polish
from .rng import lane_seed, normal


class HybridParams(NamedTuple):
    fabrik: FabrikParams   #: FABRIK stage (tolerance, joint gains)
    de: DEParams           #: DE stage (F, CR, tol, objective weights)
    spread: jnp.ndarray    #: () rad, SD of the members seeded around the FABRIK solution


class HybridState(NamedTuple):
    de: DEState                    #: the DE population (stage 3)
    fabrik_iterations: jnp.ndarray  #: () int32, FABRIK iterations of the seed (stage 1)


def hybrid_params(n_joints: int = 2, spread_deg: float = 0.5) -> HybridParams:
    return HybridParams(FabrikParams(jnp.asarray(1e-4), jnp.asarray(1.0)), de_params(n_joints),
                        jnp.asarray(jnp.deg2rad(spread_deg)))


@functools.lru_cache(maxsize=None)
def make_hybrid(pop_size: int = 50, generations: int = 25, fabrik_iterations: int = 15,
                polish_steps: int = 3, n_spread: int | None = None,
                strategy: str = "best1bin", bound_rule: str = "reinit",
                stall_generations: int = 0, stall_tol: float = 0.0) -> Solver:
    """Hybrid solver; ``polish_steps=0`` is the paper's version as published.

    ``stall_generations``, ``stall_tol``: DE's stall rule (``make_de``; 0: off, the
    paper's), on the DE stage."""
    _check(strategy, bound_rule, pop_size)
    stall_key, stall = stall_static(stall_generations, stall_tol)
    n_spread = pop_size // 2 if n_spread is None else n_spread
    if not 0 <= n_spread <= pop_size - 2:
        raise ValueError(f"n_spread must be in [0, pop_size - 2], got {n_spread}")

    fabrik = make_fabrik(fabrik_iterations)
    de = make_de(pop_size, generations, strategy, bound_rule)

    def default_params():
        return hybrid_params()

    def seeded_population(problem, seed, q_seed, params):
        chain = problem.chain
        x = random_population(problem, seed, pop_size)               # (n, P), x[:,0]=q_prev
        z = normal(seed, -2, (chain.n_joints, n_spread), x.dtype)
        around = clamp_to_limits(chain, (q_seed[:, None] + params.spread * z).T).T
        x = x.at[:, 2:2 + n_spread].set(around.astype(x.dtype))
        x = x.at[:, 1].set(problem.q_prev.astype(x.dtype))
        return x.at[:, 0].set(q_seed.astype(x.dtype))

    def init(problem: Problem, key, params) -> HybridState:
        # 1. FABRIK through its protocol: init, then its step to tolerance
        seeded = fabrik.init(problem, key, params.fabrik)
        seeded = iterate(fabrik.step, fabrik.error, problem, seeded, params.fabrik,
                         fabrik.tolerance(params.fabrik), fabrik_iterations)
        # 2. the DE population around its solution (Alg. 1 l.2–3)
        seed = lane_seed(key)
        x = seeded_population(problem, seed, seeded.state.q, params)
        return HybridState(evaluate_population(problem, x, params.de, seed), seeded.iterations)

    def step(problem: Problem, state, params) -> HybridState:
        # 3. DE generations: DE's own step
        return state._replace(de=de.step(problem, state.de, params.de))

    def finish(problem: Problem, finite, run: Run, params) -> SolveResult:
        chain = problem.chain
        state, f_it = run.state.de, run.state.fabrik_iterations
        best = jnp.argmin(state.f)
        q = state.x[:, best]
        err = member_error(problem, q)   # libm trig, as every solver reports
        evals = f_it * (chain.n_joints + 1) + pop_size * (run.iterations + 1)
        p_it = jnp.int32(0)
        if polish_steps:  # 4. the LM polish
            q_p, err_p, hist_p = lm_polish(chain, problem.target, q, polish_steps)
            # steps until the error first fell below tol, as for the other stages
            # (the polish itself always runs its fixed number of steps)
            p_it = jnp.where(err <= params.de.tol, 0, first_below(hist_p, params.de.tol))
            better = err_p < err
            q, err = jnp.where(better, q_p, q), jnp.where(better, err_p, err)
            evals = evals + polish_steps * (chain.n_joints + 1)
        return finish_result(problem, finite, q, err,
                             stage_counts(f_it, run.iterations, p_it), run.history, evals,
                             params.de.tol)

    static = (pop_size, generations, fabrik_iterations, polish_steps, n_spread, strategy,
              bound_rule) + stall_key
    return iterative_solver("hybrid", static, generations, default_params, init, step,
                            lambda s: best_error(s.de), lambda p: p.de.tol, finish, stall)
