"""Global-best particle swarm optimisation (Kennedy & Eberhart 1995; constriction
form of Clerc & Kennedy 2002: χ = 0.7298, c1 = c2 = 1.49618).

v ← w v + c1 r1 (p_best − x) + c2 r2 (g_best − x),  |v| ≤ v_max·(hi − lo),
x ← x + v; a component that leaves the limits is put on the bound and its
velocity zeroed (absorbing walls).  Population (n, P), joint-major; member 0
starts at the previous solution.  Paper budget: 30 iterations.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp

from .base import Problem, Solver, SolveResult, stage_counts
from .common import Run, iterative_solver, member_error
from .common import finish as finish_result
from .de import random_population
from .objective import Weights, default_weights, population_objective
from .rng import lane_seed, uniform


class PSOParams(NamedTuple):
    inertia: jnp.ndarray     #: () w
    cognitive: jnp.ndarray   #: () c1
    social: jnp.ndarray      #: () c2
    v_max: jnp.ndarray       #: () fraction of the joint range per iteration
    tol: jnp.ndarray         #: () rad
    weights: Weights


class PSOState(NamedTuple):
    x: jnp.ndarray       #: (n, P) positions, rad
    v: jnp.ndarray       #: (n, P) velocities, rad/iteration
    p: jnp.ndarray       #: (n, P) personal bests
    pf: jnp.ndarray      #: (P,) personal-best objective
    pe: jnp.ndarray      #: (P,) personal-best pointing error
    it: jnp.ndarray      #: () int32
    seed: jnp.ndarray    #: () uint32


def pso_params(n_joints: int = 2) -> PSOParams:
    a = jnp.asarray
    return PSOParams(a(0.7298), a(1.49618), a(1.49618), a(0.2), a(1e-4),
                     default_weights(n_joints))


def pso_iteration(problem: Problem, s: PSOState, params: PSOParams) -> PSOState:
    chain = problem.chain
    n, pop = s.x.shape
    dt = s.x.dtype
    u = uniform(s.seed, s.it, (2 * n, pop), dt)
    g = s.p[:, jnp.argmin(s.pf)][:, None]
    lo, hi = chain.limits[:, :1], chain.limits[:, 1:]
    vmax = params.v_max * (hi - lo)
    v = (params.inertia * s.v + params.cognitive * u[:n] * (s.p - s.x)
         + params.social * u[n:] * (g - s.x))
    v = jnp.clip(v, -vmax, vmax)
    x = s.x + v
    out = (x < lo) | (x > hi)
    x = jnp.clip(x, lo, hi)
    v = jnp.where(out, 0.0, v)
    f, e = population_objective(chain, x, problem.target, problem.q_prev, params.weights)
    better = f < s.pf
    return PSOState(x, v, jnp.where(better[None], x, s.p), jnp.where(better, f, s.pf),
                    jnp.where(better, e, s.pe), s.it + 1, s.seed)


def best_error(s: PSOState) -> jnp.ndarray:
    """Pointing error of the best personal best (the error the stopping rule watches)."""
    return s.pe[jnp.argmin(s.pf)]


@functools.lru_cache(maxsize=None)
def make_pso(pop_size: int = 50, iterations: int = 30) -> Solver:
    if pop_size < 2:
        raise ValueError(f"PSO needs at least 2 particles, got {pop_size}")

    def default_params():
        return pso_params()

    def init(problem: Problem, key, params) -> PSOState:
        seed = lane_seed(key)
        chain = problem.chain
        x = random_population(problem, seed, pop_size)
        lo, hi = chain.limits[:, :1], chain.limits[:, 1:]
        v = (uniform(seed, -3, x.shape, x.dtype) - 0.5) * 0.2 * (hi - lo)
        f, e = population_objective(chain, x, problem.target, problem.q_prev, params.weights)
        return PSOState(x, v, x, f, e, jnp.int32(0), seed)

    def step(problem: Problem, s, params):
        return pso_iteration(problem, s, params)

    def finish(problem: Problem, finite, run: Run, params) -> SolveResult:
        s = run.state
        best = jnp.argmin(s.pf)
        return finish_result(problem, finite, s.p[:, best], member_error(problem, s.p[:, best]),
                             stage_counts(population=run.iterations), run.history,
                             pop_size * (run.iterations + 1), params.tol)

    return iterative_solver("pso", (pop_size, iterations), iterations, default_params, init,
                            step, best_error, lambda p: p.tol, finish)
