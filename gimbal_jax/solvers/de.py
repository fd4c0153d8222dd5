"""Differential evolution (Storn & Price 1997; paper §2.2.2, Alg. 1 l.13–22).

Strategies: ``rand1bin``  v = x_r1 + F (x_r2 − x_r3);
            ``best1bin``  v = x_best + F (x_r1 − x_r2)   (scipy's default);
            ``current_to_best1bin``  v = x_i + F (x_best − x_i) + F (x_r1 − x_r2);
binomial crossover u_j = v_j if rand ≤ CR or j = j_rand else x_j (Alg. 1 l.18);
greedy selection u replaces x if f(u) ≤ f(x) (Alg. 1 l.21).  r1, r2, r3 are
distinct and ≠ i.  Out-of-bounds trial components follow a named rule
(``components/bounds.py``, the one copy, shared with the NumPy runtime).  Random
numbers come from the counter-based hash of ``rng.py``, drawn once per generation
for the whole population.

The population is laid out joint-major, (n, P), so the objective is elementwise;
``solve`` stops a lane when its best pointing error is ≤ tol or after ``generations``
(under vmap the batch runs until its last lane stops; finished lanes are frozen and
their iterations-to-tolerance recorded).  The reported error of the best member is
recomputed with libm's trig (``common.member_error``).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp

from .base import Problem, Solver, SolveResult, stage_counts
from .common import Run, iterative_solver, member_error
from .common import finish as finish_result
from .objective import Weights, default_weights, population_objective
from .rng import lane_seed, uniform

from ..components.bounds import BOUND_RULES, apply_bounds  # noqa: E402
from ..components.stall import stall_argument  # noqa: E402
from ..names import DE_STRATEGIES as STRATEGIES  # noqa: E402


class DEParams(NamedTuple):
    F: jnp.ndarray        #: () mutation factor (paper: 0.8)
    CR: jnp.ndarray       #: () crossover rate (paper: 0.9)
    tol: jnp.ndarray      #: () rad, pointing-error tolerance
    weights: Weights      #: objective weights


class DEState(NamedTuple):
    x: jnp.ndarray        #: (n, P) rad, joint-major (structure of arrays)
    f: jnp.ndarray        #: (P,) objective
    e: jnp.ndarray        #: (P,) pointing error, rad
    gen: jnp.ndarray      #: () int32, generations done
    seed: jnp.ndarray     #: () uint32, lane seed of the hash generator


def de_params(n_joints: int = 2, F=0.8, CR=0.9, tol=1e-4) -> DEParams:
    return DEParams(jnp.asarray(F), jnp.asarray(CR), jnp.asarray(tol),
                    default_weights(n_joints))


def _distinct_indices(u: jnp.ndarray, pop: int):
    """r1, r2, r3 (P,) distinct and ≠ i, from three uniform rows u (3, P)."""
    i = jnp.arange(pop)
    o1 = 1 + jnp.floor(u[0] * (pop - 1)).astype(jnp.int32)        # 1..P-1
    o2 = 1 + jnp.floor(u[1] * (pop - 2)).astype(jnp.int32)        # 1..P-2
    o2 = o2 + (o2 >= o1)
    a, b = jnp.minimum(o1, o2), jnp.maximum(o1, o2)
    o3 = 1 + jnp.floor(u[2] * (pop - 3)).astype(jnp.int32)        # 1..P-3
    o3 = o3 + (o3 >= a)
    o3 = o3 + (o3 >= b)
    return (i + o1) % pop, (i + o2) % pop, (i + o3) % pop


def _members(x: jnp.ndarray, *indices: jnp.ndarray) -> list[jnp.ndarray]:
    """``x[:, idx]`` (n, len(idx)) for each index vector, as one gather of whole members.

    The same values as indexing each one; but one gather of rows of ``x.T`` (slices
    of n joints, indices promised in bounds) instead of one gather per vector and
    per joint: under vmap over targets, XLA's CPU gather costs per index, and this
    one was a third of a DE generation (``gimbal-jax bench ik``).
    """
    idx = jnp.concatenate(indices)
    rows = x.T.at[idx].get(mode="promise_in_bounds").T        # (n, Σ len)
    out, start = [], 0
    for i in indices:
        out.append(rows[:, start:start + i.shape[0]])
        start += i.shape[0]
    return out


def de_generation(problem: Problem, state: DEState, params: DEParams, strategy: str,
                  bound_rule: str) -> DEState:
    """One DE generation for one lane (population (n, P))."""
    chain = problem.chain
    x, f = state.x, state.f
    n, pop = x.shape
    dt = x.dtype
    u = uniform(state.seed, state.gen, (4 + 2 * n, pop), dt)
    r1, r2, r3 = _distinct_indices(u[:3], pop)
    best = jnp.argmin(f)[None]
    F = params.F.astype(dt)
    if strategy == "rand1bin":
        x1, x2, x3 = _members(x, r1, r2, r3)
        v = x1 + F * (x2 - x3)
    elif strategy == "best1bin":
        xb, x1, x2 = _members(x, best, r1, r2)
        v = xb + F * (x1 - x2)
    elif strategy == "current_to_best1bin":
        xb, x1, x2 = _members(x, best, r1, r2)
        v = x + F * (xb - x) + F * (x1 - x2)
    else:
        raise ValueError(f"unknown DE strategy {strategy!r}; expected one of {STRATEGIES}")
    j_rand = jnp.floor(u[3] * n).astype(jnp.int32)
    cross = (u[4:4 + n] <= params.CR.astype(dt)) | (jnp.arange(n)[:, None] == j_rand[None, :])
    trial = jnp.where(cross, v, x)
    lo, hi = chain.limits[:, :1], chain.limits[:, 1:]
    trial = apply_bounds(bound_rule, trial, x, lo, hi, u[4 + n:])
    f_t, e_t = population_objective(chain, trial, problem.target, problem.q_prev,
                                    params.weights)
    better = f_t <= f
    return DEState(x=jnp.where(better[None, :], trial, x), f=jnp.where(better, f_t, f),
                   e=jnp.where(better, e_t, state.e), gen=state.gen + 1, seed=state.seed)


def evaluate_population(problem: Problem, x: jnp.ndarray, params: DEParams, seed,
                        gen0=0) -> DEState:
    """DEState for a population x (n, P)."""
    f, e = population_objective(problem.chain, x, problem.target, problem.q_prev,
                                params.weights)
    return DEState(x=x, f=f, e=e, gen=jnp.int32(gen0), seed=seed)


def random_population(problem: Problem, seed, pop: int, stream: int = -1) -> jnp.ndarray:
    """Uniform members inside the limits, (n, pop); member 0 is q_prev (warm start)."""
    chain = problem.chain
    lo, hi = chain.limits[:, :1], chain.limits[:, 1:]
    u = uniform(seed, stream, (chain.n_joints, pop), chain.origins.dtype)
    x = lo + u * (hi - lo)
    return x.at[:, 0].set(problem.q_prev)


def best_error(state) -> jnp.ndarray:
    """Pointing error of the member with the best objective (the error DE's stopping
    rule watches)."""
    return state.e[jnp.argmin(state.f)]


def _check(strategy, bound_rule, pop_size):
    if strategy not in STRATEGIES:
        raise ValueError(f"unknown DE strategy {strategy!r}; expected one of {STRATEGIES}")
    if bound_rule not in BOUND_RULES:
        raise ValueError(f"unknown bound rule {bound_rule!r}; expected one of {BOUND_RULES}")
    if pop_size < 4:
        raise ValueError(f"DE needs a population of at least 4, got {pop_size}")


def stall_static(stall_generations: int, stall_tol: float) -> tuple[tuple, tuple | None]:
    """(what the stall rule adds to a solver's static key, ``iterate``'s ``stall``
    argument): nothing and None when it is off (k = 0), so a solver without it keeps
    the key and the program it had before the rule existed."""
    stall = stall_argument(stall_generations, stall_tol)
    return ((), None) if stall is None else ((("stall",) + stall,), stall)


@functools.lru_cache(maxsize=None)
def make_de(pop_size: int = 50, generations: int = 25,
            strategy: str = "best1bin", bound_rule: str = "reinit",
            stall_generations: int = 0, stall_tol: float = 0.0) -> Solver:
    """DE solver: pop 50, CR 0.9, F 0.8 by default (paper Table 1).

    The default strategy best/1/bin with re-initialisation of out-of-bounds
    components was chosen by measurement (``gimbal-jax bench ik``: lowest p95
    error at 25 generations on the reference targets of the three strategies).
    ``stall_generations`` k ≥ 1: also stop after k generations in which the best
    member's pointing error did not improve by more than ``stall_tol`` rad
    (``components/stall.py``); 0 (the default, the paper's): off.
    """
    _check(strategy, bound_rule, pop_size)
    stall_key, stall = stall_static(stall_generations, stall_tol)

    def default_params():
        return de_params()

    def init(problem: Problem, key, params) -> DEState:
        seed = lane_seed(key)
        return evaluate_population(problem, random_population(problem, seed, pop_size),
                                   params, seed)

    def step(problem: Problem, state, params) -> DEState:
        return de_generation(problem, state, params, strategy, bound_rule)

    def finish(problem: Problem, finite, run: Run, params) -> SolveResult:
        state = run.state
        best = jnp.argmin(state.f)
        return finish_result(problem, finite, state.x[:, best],
                             member_error(problem, state.x[:, best]),
                             stage_counts(population=run.iterations), run.history,
                             pop_size * (run.iterations + 1), params.tol)

    return iterative_solver("de", (pop_size, generations, strategy, bound_rule) + stall_key,
                            generations, default_params, init, step, best_error,
                            lambda p: p.tol, finish, stall)
