"""Real-coded genetic algorithm (Deb & Agrawal 1995 SBX; Deb 2001 polynomial mutation).

Per generation: binary tournament selection of P parents; crossover of pairs
with probability pc — simulated binary (SBX, index η_c) or blend (BLX-α);
mutation per component with probability pm — polynomial (index η_m) or
Gaussian (SD σ·range); children clipped to the limits; elitism: the best
``n_elite`` parents replace the first children.  Population (n, P), joint-major;
member 0 starts at the previous solution.  Paper budget: 28 generations.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp

from .base import Problem, Solver, SolveResult, stage_counts
from .common import Run, iterative_solver, member_error
from .common import finish as finish_result
from .de import best_error, random_population
from .objective import Weights, default_weights, population_objective
from .rng import lane_seed, normal, uniform

CROSSOVERS = ("sbx", "blend")
MUTATIONS = ("polynomial", "gaussian")


class GAParams(NamedTuple):
    crossover_prob: jnp.ndarray   #: () pc
    eta_c: jnp.ndarray            #: () SBX distribution index
    alpha: jnp.ndarray            #: () BLX-α
    mutation_prob: jnp.ndarray    #: () pm per component
    eta_m: jnp.ndarray            #: () polynomial-mutation index
    sigma: jnp.ndarray            #: () Gaussian-mutation SD, fraction of the range
    tol: jnp.ndarray              #: () rad
    weights: Weights


class GAState(NamedTuple):
    x: jnp.ndarray      #: (n, P)
    f: jnp.ndarray      #: (P,)
    e: jnp.ndarray      #: (P,)
    gen: jnp.ndarray
    seed: jnp.ndarray


def ga_params(n_joints: int = 2) -> GAParams:
    a = jnp.asarray
    return GAParams(a(0.9), a(15.0), a(0.5), a(1.0 / n_joints), a(20.0), a(0.05), a(1e-4),
                    default_weights(n_joints))


def ga_generation(problem: Problem, s: GAState, params: GAParams, crossover: str,
                  mutation: str, n_elite: int) -> GAState:
    chain = problem.chain
    n, pop = s.x.shape
    half = pop // 2
    dt = s.x.dtype
    u = uniform(s.seed, s.gen, (4 + 4 * n, pop), dt)
    # binary tournaments: 2 candidates per parent slot
    a = jnp.floor(u[0] * pop).astype(jnp.int32)
    b = jnp.floor(u[1] * pop).astype(jnp.int32)
    parents = jnp.where(s.f[a] <= s.f[b], a, b)
    p1, p2 = s.x[:, parents[:half]], s.x[:, parents[half:2 * half]]
    lo, hi = chain.limits[:, :1], chain.limits[:, 1:]
    uc = u[4:4 + n, :half]
    if crossover == "sbx":
        eta = params.eta_c
        beta = jnp.where(uc <= 0.5, (2 * uc) ** (1 / (eta + 1)),
                         (1 / jnp.maximum(2 * (1 - uc), 1e-12)) ** (1 / (eta + 1)))
        c1 = 0.5 * ((1 + beta) * p1 + (1 - beta) * p2)
        c2 = 0.5 * ((1 - beta) * p1 + (1 + beta) * p2)
    elif crossover == "blend":
        g1 = (1 + 2 * params.alpha) * uc - params.alpha            # γ ~ U[−α, 1 + α]
        g2 = (1 + 2 * params.alpha) * u[4 + 3 * n:4 + 4 * n, :half] - params.alpha
        c1 = p1 + g1 * (p2 - p1)
        c2 = p2 + g2 * (p1 - p2)
    else:
        raise ValueError(f"unknown crossover {crossover!r}; expected one of {CROSSOVERS}")
    do_cross = (u[2, :half] < params.crossover_prob)[None]
    c1, c2 = jnp.where(do_cross, c1, p1), jnp.where(do_cross, c2, p2)
    children = jnp.concatenate([c1, c2], axis=1)
    if children.shape[1] < pop:  # odd population: carry one tournament winner
        children = jnp.concatenate([children, s.x[:, parents[-1:]]], axis=1)
    um = u[4 + n:4 + 2 * n]
    mutate = u[4 + 2 * n:4 + 3 * n] < params.mutation_prob
    if mutation == "polynomial":
        eta = params.eta_m
        delta = jnp.where(um < 0.5, (2 * um) ** (1 / (eta + 1)) - 1,
                          1 - (2 * (1 - um)) ** (1 / (eta + 1)))
        mutated = children + delta * (hi - lo)
    elif mutation == "gaussian":
        mutated = children + params.sigma * (hi - lo) * normal(s.seed, s.gen + 100000,
                                                               children.shape, dt)
    else:
        raise ValueError(f"unknown mutation {mutation!r}; expected one of {MUTATIONS}")
    children = jnp.clip(jnp.where(mutate, mutated, children), lo, hi)
    if n_elite:
        _, elite = jax.lax.top_k(-s.f, n_elite)
        children = children.at[:, :n_elite].set(s.x[:, elite])
    f, e = population_objective(chain, children, problem.target, problem.q_prev,
                                params.weights)
    return GAState(children, f, e, s.gen + 1, s.seed)


@functools.lru_cache(maxsize=None)
def make_ga(pop_size: int = 50, generations: int = 28, crossover: str = "sbx",
            mutation: str = "polynomial", n_elite: int = 2) -> Solver:
    if crossover not in CROSSOVERS:
        raise ValueError(f"unknown crossover {crossover!r}; expected one of {CROSSOVERS}")
    if mutation not in MUTATIONS:
        raise ValueError(f"unknown mutation {mutation!r}; expected one of {MUTATIONS}")
    if not 0 <= n_elite < pop_size or pop_size < 4:
        raise ValueError("GA needs pop_size ≥ 4 and 0 ≤ n_elite < pop_size")

    def default_params():
        return ga_params()

    def init(problem: Problem, key, params) -> GAState:
        seed = lane_seed(key)
        x = random_population(problem, seed, pop_size)
        f, e = population_objective(problem.chain, x, problem.target, problem.q_prev,
                                    params.weights)
        return GAState(x, f, e, jnp.int32(0), seed)

    def step(problem, s, params):
        return ga_generation(problem, s, params, crossover, mutation, n_elite)

    def finish(problem: Problem, finite, run: Run, params) -> SolveResult:
        s = run.state
        best = jnp.argmin(s.f)
        return finish_result(problem, finite, s.x[:, best], member_error(problem, s.x[:, best]),
                             stage_counts(population=run.iterations), run.history,
                             pop_size * (run.iterations + 1), params.tol)

    return iterative_solver("ga", (pop_size, generations, crossover, mutation, n_elite),
                            generations, default_params, init, step, best_error,
                            lambda p: p.tol, finish)
