"""NumPy twin of :mod:`gimbal_jax.solvers.hybrid`: FABRIK → DE → LM polish (paper §2.2.3,
Algorithm 1, with our optional polish).

1. FABRIK from q_prev to its tolerance, through its protocol (``fabrik.make_fabrik``);
2. the DE population seeded (Alg. 1 l.2–3): member 0 the FABRIK solution, member 1
   q_prev, ``n_spread`` members N(seed, spread²) clamped into the limits, the rest
   uniform inside them;
3. DE generations (DE's own step) until the best pointing error ≤ the DE tolerance
   (or DE's stall rule stops them, where the artifact turns it on);
4. ``polish_steps`` Levenberg–Marquardt steps from the DE best (``polish.lm_polish``),
   kept if they lower the error.

On the protocol (``protocol.py``) as on the JAX side: init is stages 1–2, step is
DE's step, finish is stage 4.  Every stage is counted as the JAX hybrid counts it:
``stages`` = (FABRIK iterations until its tolerance, DE generations until the DE
tolerance, polish steps until the DE tolerance: 0 when DE already met it), and a
solve's ``iterations`` is their total.

What differs from JAX, by design (``solver.py``'s module docstring): DE is skipped
when the FABRIK seed already meets the DE tolerance and the objective is the
pointing error alone (the seed is a DE member, so DE would stop at generation 0
with a best member at least as good); the polish stops early at ``POLISH_FLOOR``.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .de import DEState, Objective, best_error, hand_back, make_de, random_population
from .polish import POLISH_FLOOR, lm_polish
from .protocol import NumpySolver, Problem, Result, Run, iterate, stage_counts

__all__ = ["HybridState", "make_hybrid", "seeded_population"]


class HybridState(NamedTuple):
    de: DEState                 #: the DE population (stage 3)
    fabrik_iterations: int      #: FABRIK iterations of the seed (stage 1)
    de_ran: bool                #: False when DE was skipped (the seed met the tolerance)
    seed_error: float           #: rad, the FABRIK seed's own pointing error


def seeded_population(problem: Problem, q_seed, pop: int, n_spread: int,
                      spread: float) -> np.ndarray:
    """Initial population (n, pop) rad (Alg. 1 l.2–3): uniform inside the limits;
    members 2 … 1 + n_spread N(q_seed, spread²) (spread rad) clamped into the limits;
    member 1 q_prev; member 0 the FABRIK seed q_seed (n,)."""
    fc = problem.fc
    lo, hi = fc.lo_col, fc.hi_col
    x = random_population(problem, pop)
    seed = np.asarray(q_seed).reshape(fc.n, 1)
    if n_spread:
        z = problem.rng.standard_normal((fc.n, n_spread))
        x[:, 2:2 + n_spread] = np.clip(seed + spread * z, lo, hi)
    x[:, 1] = problem.q_prev
    x[:, 0] = q_seed
    return x


def make_hybrid(fabrik: NumpySolver, objective: Objective, pop_size: int, generations: int,
                F: float, CR: float, tol: float, strategy: str, bound_rule: str,
                n_spread: int, spread: float, polish_steps: int, stall_generations: int = 0,
                stall_tol: float = 0.0) -> NumpySolver:
    """The hybrid on the protocol: ``fabrik`` the seed's solver; the DE stage as
    ``de.make_de`` (tol rad, the hybrid's tolerance; its stall rule ``stall_generations``,
    ``stall_tol`` rad, 0: off); n_spread members around the seed with SD spread rad;
    ``polish_steps`` LM steps (0: the paper's version)."""
    de = make_de(objective, pop_size, generations, F, CR, tol, strategy, bound_rule,
                 stall_generations, stall_tol)

    def init(problem: Problem) -> HybridState:
        # 1. FABRIK through its protocol: init, then its step to tolerance
        seeded = iterate(fabrik.step, fabrik.error, problem, fabrik.init(problem),
                         fabrik.tolerance, fabrik.max_iterations)
        q, err = seeded.state.q, seeded.error
        if objective.pure and err <= tol:   # DE would stop at generation 0 (docstring)
            one = np.asarray(q, np.float64).reshape(-1, 1)
            e = np.array([err])
            return HybridState(DEState(one, e, e, 0, 0, None), seeded.iterations, False, err)
        # 2. the DE population around its solution (Alg. 1 l.2–3)
        x = seeded_population(problem, q, pop_size, n_spread, spread)
        return HybridState(de.init(problem, x), seeded.iterations, True, err)

    def step(problem: Problem, state: HybridState) -> HybridState:
        # 3. DE generations: DE's own step
        return state._replace(de=de.step(problem, state.de))

    def finish(problem: Problem, run: Run) -> Result:
        fc = problem.fc
        state = run.state
        d = hand_back(problem.rng, state.de)
        q, err = [float(v) for v in d.x[:, d.best]], float(d.e[d.best])
        evals = state.fabrik_iterations * (fc.n + 1)
        if state.de_ran:
            evals += pop_size * (run.iterations + 1)
        p_it = 0
        if polish_steps:  # 4. the LM polish, from the DE best (or the seed, exact error)
            q_p, err_p, to_tol = lm_polish(fc, problem.target, q, polish_steps,
                                           floor=POLISH_FLOOR, tol=tol,
                                           err=None if state.de_ran else state.seed_error)
            # steps until the error first fell to tol, as for the other stages (the
            # polish itself runs its steps to POLISH_FLOOR)
            p_it = 0 if err <= tol else to_tol
            if err_p < err:
                q, err = q_p, err_p
            evals += polish_steps * (fc.n + 1)
        return Result(q, err, stage_counts(state.fabrik_iterations, run.iterations, p_it),
                      evals)

    return NumpySolver("hybrid", generations, tol, init, step,
                       lambda s: best_error(s.de), finish, deterministic=False,
                       stall=de.stall)
