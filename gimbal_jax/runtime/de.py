"""NumPy twin of :mod:`gimbal_jax.solvers.de` (differential evolution, vectorised).

Storn & Price 1997; paper §2.2.2, Algorithm 1 l.13–22.  Strategies (:data:`MUTATIONS`):
``rand1bin``  v = x_r1 + F (x_r2 − x_r3); ``best1bin``  v = x_best + F (x_r1 − x_r2);
``current_to_best1bin``  v = x_i + F (x_best − x_i) + F (x_r1 − x_r2);
binomial crossover (u_j = v_j if rand ≤ CR or j = j_rand); out-of-bounds
components by a named rule (``components/bounds.py``, the one copy, which the JAX
solver calls too); greedy selection f(u) ≤ f(x).  The population is joint-major,
x (n, P).

One generation consumes one (4 + 2n, P) block of uniforms laid out exactly
as the JAX solver's (rows 0–2 the donor indices, 3 j_rand, 4…4+n crossover,
the rest the bound rule), so a generation can be compared with the JAX one
on the same numbers; the runtime draws them from its NumPy ``Generator``.

On the solver protocol (``protocol.py``): :func:`make_de` is init (evaluate the
population; draw the uniforms of the whole budget in one call) and step (one
generation on the next block), like ``solvers.de.make_de``; its finish hands the
draws of the generations an early stop left unused back to the generator, so the
stream is the one of one ``rng.random((4 + 2n, P))`` call per generation.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..components.bounds import BOUND_RULES, apply_bounds, check_bound_rule, reinit_values
from ..components.stall import stall_argument
from ..names import DE_STRATEGIES as STRATEGIES
from .kinematics import FastChain
from .protocol import NumpySolver, Problem, Result, Run, iterate, stage_counts

__all__ = ["BOUND_RULES", "DEState", "Draws", "MUTATIONS", "Objective", "STRATEGIES",
           "apply_bounds", "de_generation", "make_de", "random_population", "run_de"]


def _rand1(x, b, d, F):
    """DE/rand/1: v = x_r1 + F (x_r2 − x_r3); d (n, 3, P) the donors r1, r2, r3."""
    return d[:, 0] + F * (d[:, 1] - d[:, 2])


def _best1(x, b, d, F):
    """DE/best/1: v = x_best + F (x_r1 − x_r2); b the best member's index."""
    return x[:, b:b + 1] + F * (d[:, 0] - d[:, 1])


def _current_to_best1(x, b, d, F):
    """DE/current-to-best/1: v = x_i + F (x_best − x_i) + F (x_r1 − x_r2)."""
    return x + F * (x[:, b:b + 1] - x) + F * (d[:, 0] - d[:, 1])


#: strategy name → (mutation (x (n, P), best index, donors (n, k, P), F) → v (n, P),
#: k the donors it reads); binomial crossover for all three (the ``bin``)
MUTATIONS = {"rand1bin": (_rand1, 3), "best1bin": (_best1, 2),
             "current_to_best1bin": (_current_to_best1, 2)}


def _check(strategy: str, bound_rule: str) -> None:
    if strategy not in MUTATIONS:
        raise ValueError(f"unknown DE strategy {strategy!r}; expected one of {STRATEGIES}")
    check_bound_rule(bound_rule)


class _Cache(dict):
    def __init__(self, make):
        super().__init__()
        self._make = make

    def __missing__(self, pop):
        v = self[pop] = self._make(pop)
        return v


_SPAN = _Cache(lambda pop: np.array([[pop - 1.0], [pop - 2.0], [pop - 3.0]]))
_ARANGE = _Cache(lambda pop: np.arange(pop))


def _donors_and_crossover(u: np.ndarray, n: int, CR: float, k: int):
    """Donor indices (G, k, P) and crossover masks (G, n, P) from G generations'
    uniforms u (G, 4 + 2n, P), the JAX solver's formulas on a whole block at once.

    Offsets o1 ∈ 1..P−1, o2 ∈ 1..P−2 skipping o1, o3 ∈ 1..P−3 skipping both,
    r = (i + o) mod P: distinct and ≠ i.  j_rand = ⌊u_3 n⌋ always crosses (Alg. 1 l.18).
    """
    G, _, pop = u.shape
    o = 1 + (u[:, :k] * _SPAN[pop][:k]).astype(np.int64)   # u·span ≥ 0: trunc = floor
    o[:, 1] += o[:, 1] >= o[:, 0]
    if k == 3:
        a, b = np.minimum(o[:, 0], o[:, 1]), np.maximum(o[:, 0], o[:, 1])
        o[:, 2] += o[:, 2] >= a
        o[:, 2] += o[:, 2] >= b
    r = (_ARANGE[pop] + o) % pop
    j_rand = (u[:, 3] * n).astype(np.int64)
    cross = u[:, 4:4 + n] <= CR
    cross[np.arange(G)[:, None], j_rand, _ARANGE[pop]] = True
    return r, cross


class Objective:
    """f(q) of ``gimbal_jax.solvers.objective`` for a population, (f, e) each (P,).

    f = e + w_motion Σ I_i Δq_i² + w_smooth max Δq_i² + w_limit Σ relu(m0 − margin_i)²
    (+ w_roll |roll| for n ≥ 3), Δq = q − q_prev; e the pointing error (rad).
    With all weights 0 (the paper's objective) f is e and only e is computed.
    """

    def __init__(self, fc: FastChain, weights: dict):
        self.fc = fc
        n = fc.n
        self.motion = float(weights.get("motion", 0.0))
        self.smooth = float(weights.get("smooth", 0.0))
        self.limit = float(weights.get("limit", 0.0))
        self.margin = float(weights.get("margin", np.radians(5.0)))
        self.roll = float(weights.get("roll", 0.0)) if n >= 3 else 0.0
        self.inertia = np.broadcast_to(np.asarray(weights.get("inertia", 1.0), np.float64),
                                       (n,)).reshape(n, 1).copy()
        self.pure = self.motion == 0.0 and self.smooth == 0.0 and self.limit == 0.0 \
            and self.roll == 0.0

    def set_target(self, target, q_prev) -> None:
        """Evaluate for target (3,) m and previous solution q_prev (n,) rad from now on."""
        self.target, self.q_prev = target, q_prev
        t = np.asarray(target, np.float64)
        self._t = t
        self._t9 = np.concatenate([t[[2, 0, 1]], t[[1, 2, 0]], t]).reshape(9, 1)
        self._M = self.fc.error_matrix(self._t9)
        self._q_prev = np.asarray(q_prev, np.float64).reshape(-1, 1)

    def __call__(self, x: np.ndarray):
        e = self.fc.population_error_w(x, self._M)
        if self.pure:
            return e, e
        dq = x - self._q_prev
        dq2 = dq * dq
        f = e + self.motion * (self.inertia * dq2).sum(axis=0) + self.smooth * dq2.max(axis=0)
        if self.limit:
            margin = np.minimum(x - self.fc.lo_col, self.fc.hi_col - x)
            f = f + self.limit * (np.maximum(self.margin - margin, 0.0) ** 2).sum(axis=0)
        if self.roll:
            f = f + self.roll * np.abs(self.roll_error(x))
        return f, e

    def roll_error(self, x: np.ndarray) -> np.ndarray:
        """Signed roll (P,) rad of the image about the LOS w.r.t. the base +z horizon."""
        _, los, up = self.fc.population_ray(x, with_up=True)
        ref = -los[2] * los                     # world up (0,0,1) projected ⊥ LOS
        ref[2] += 1.0
        cr = np.stack([ref[1] * up[2] - ref[2] * up[1], ref[2] * up[0] - ref[0] * up[2],
                       ref[0] * up[1] - ref[1] * up[0]])
        return np.arctan2((cr * los).sum(axis=0), (ref * up).sum(axis=0))


def _generation(objective: Objective, x, f, e, b: int, F: float, mutate, bound_rule: str,
                lo, hi, donors, cross, u_bounds, fresh=None):
    """Mutation, crossover, bounds, greedy selection: (x, f, e) of the next generation.

    x (n, P) rad, f (P,), e (P,) rad; b the best member; lo, hi rad, the limits
    ((n, 1) or (n, P)); donors (k, P) indices; cross (n, P) bool; u_bounds (n, P)
    uniforms of the bound rule (fresh: their ``reinit_values``, if computed).
    """
    v = mutate(x, b, x.take(donors, axis=1), F)
    trial = np.where(cross, v, x)
    trial = apply_bounds(bound_rule, trial, x, lo, hi, u_bounds, xp=np, fresh=fresh)
    f_t, e_t = objective(trial)
    better = f_t <= f                                   # Alg. 1 l.21: f(u) ≤ f(x)
    f_new = np.where(better, f_t, f)
    return (np.where(better, trial, x), f_new,
            f_new if objective.pure else np.where(better, e_t, e))


def de_generation(objective: Objective, x, f, e, F: float, CR: float, strategy: str,
                  bound_rule: str, u: np.ndarray):
    """One generation: (x (n, P), f (P,), e (P,)) → the same, with uniforms u (4 + 2n, P)."""
    _check(strategy, bound_rule)
    mutate, k = MUTATIONS[strategy]
    n = x.shape[0]
    donors, cross = _donors_and_crossover(u[None], n, CR, k)
    return _generation(objective, x, f, e, int(np.argmin(f)), F, mutate, bound_rule,
                       objective.fc.lo_col, objective.fc.hi_col, donors[0], cross[0],
                       u[4 + n:])


class Draws(NamedTuple):
    """The uniforms of a whole budget of G generations, drawn in one call."""

    u: np.ndarray          #: (G, 4 + 2n, P) uniforms in [0, 1), laid out as the JAX solver's
    donors: np.ndarray     #: (G, k, P) int, donor indices r1, r2[, r3] per generation
    cross: np.ndarray      #: (G, n, P) bool, crossover mask per generation
    fresh: np.ndarray      #: (G, n, P) rad, ``reinit_values`` of the bound rule's uniforms


class DEState(NamedTuple):
    x: np.ndarray          #: (n, P) rad, joint-major
    f: np.ndarray          #: (P,) objective
    e: np.ndarray          #: (P,) rad, pointing error
    gen: int               #: generations done
    best: int              #: index of the member with the lowest f
    draws: Draws | None    #: the budget's uniforms; None: drawn one generation at a time


def random_population(problem: Problem, pop: int) -> np.ndarray:
    """Uniform members inside the limits, (n, pop) rad; member 0 is q_prev (warm start)."""
    fc = problem.fc
    x = fc.lo_col + problem.rng.random((fc.n, pop)) * (fc.hi_col - fc.lo_col)
    x[:, 0] = problem.q_prev
    return x


def make_de(objective: Objective, pop_size: int, generations: int, F: float, CR: float,
            tol: float, strategy: str, bound_rule: str, stall_generations: int = 0,
            stall_tol: float = 0.0) -> NumpySolver:
    """DE on the protocol: at most ``generations`` generations of ``pop_size`` members
    until the best member's pointing error ≤ tol (rad), or, with ``stall_generations``
    k ≥ 1, until k generations have not improved it by more than ``stall_tol`` rad
    (``components/stall.py``; 0: off).  ``stages`` = (0, generations run, 0),
    evaluations pop_size × (generations + 1), as the JAX solver counts them.

    ``init(problem, x=None)`` takes the initial population x (n, P) (the hybrid's seeded
    one; by default :func:`random_population`).  The state holds the uniforms of the
    whole budget, drawn in one call when the generator can hand draws back
    (``bit_generator.advance``, PCG64's), else one block per generation.
    """
    _check(strategy, bound_rule)
    stall = stall_argument(stall_generations, stall_tol)
    mutate, k = MUTATIONS[strategy]
    fc = objective.fc
    # the limits broadcast to the population once: NumPy's broadcast of (n, 1) against
    # (n, P) costs more than the comparison itself at P = 50
    lo, hi = (np.ascontiguousarray(np.broadcast_to(c, (fc.n, pop_size)))
              for c in (fc.lo_col, fc.hi_col))

    def init(problem: Problem, x=None) -> DEState:
        objective.set_target(problem.target, problem.q_prev)
        if x is None:
            x = random_population(problem, pop_size)
        n, pop = x.shape
        f, e = objective(x)
        b = int(f.argmin())
        draws = None
        if generations > 0 and e[b] > tol and hasattr(problem.rng.bit_generator, "advance"):
            u = problem.rng.random((generations, 4 + 2 * n, pop))
            fresh = reinit_values(problem.fc.lo_col, problem.fc.hi_col, u[:, 4 + n:])
            draws = Draws(u, *_donors_and_crossover(u, n, CR, k), fresh)
        return DEState(x, f, e, 0, b, draws)

    def step(problem: Problem, state: DEState) -> DEState:
        x, f, e, g, b, draws = state
        n = x.shape[0]
        if draws is None:   # cannot hand draws back: one block a generation
            u = problem.rng.random((4 + 2 * n, x.shape[1]))
            donors, cross = _donors_and_crossover(u[None], n, CR, k)
            donors, cross, u_bounds, fresh = donors[0], cross[0], u[4 + n:], None
        else:
            donors, cross = draws.donors[g], draws.cross[g]
            u_bounds, fresh = draws.u[g, 4 + n:], draws.fresh[g]
        x, f, e = _generation(objective, x, f, e, b, F, mutate, bound_rule, lo, hi, donors,
                              cross, u_bounds, fresh)
        return DEState(x, f, e, g + 1, int(f.argmin()), draws)

    def finish(problem: Problem, run: Run) -> Result:
        state = hand_back(problem.rng, run.state)
        b = state.best
        return Result([float(v) for v in state.x[:, b]], float(state.e[b]),
                      stage_counts(population=run.iterations), pop_size * (run.iterations + 1))

    return NumpySolver("de", generations, tol, init, step, best_error, finish,
                       deterministic=False, stall=stall)


def best_error(state: DEState) -> float:
    """Pointing error (rad) of the member with the best objective (the error DE's
    stopping rule watches)."""
    return state.e[state.best]


def hand_back(rng: np.random.Generator, state: DEState) -> DEState:
    """Move the generator back by the draws of the generations not run, so that the
    next solve sees the stream of one block a generation; returns the state."""
    d = state.draws
    if d is not None and state.gen < d.u.shape[0]:
        rng.bit_generator.advance(-(d.u.shape[0] - state.gen) * d.u.shape[1] * d.u.shape[2])
    return state


def run_de(objective: Objective, x, F: float, CR: float, tol: float, generations: int,
           strategy: str, bound_rule: str, rng: np.random.Generator):
    """Generations until the best member's pointing error ≤ tol (or the budget), for the
    target last given to ``objective.set_target``.

    Returns (x, f, e, generations run); the initial population x (n, P) is evaluated here.
    Same numbers as calling :func:`de_generation` once per generation with
    ``rng.random((4 + 2n, P))``, and the same stream afterwards (:func:`make_de`).
    """
    solver = make_de(objective, x.shape[1], generations, F, CR, tol, strategy, bound_rule)
    problem = Problem(objective.fc, objective.target, objective.q_prev, rng)
    run = iterate(solver.step, solver.error, problem, solver.init(problem, x), tol,
                  generations)
    state = hand_back(rng, run.state)
    return state.x, state.f, state.e, run.iterations
