"""Warm-started tracking: a sequence of targets solved with ``lax.scan`` carrying q."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model.chain import Chain
from ..compiled import cached
from .base import Problem, Solver, SolveResult


def track(solver: Solver, chain: Chain, targets: jnp.ndarray, q0: jnp.ndarray, key,
          params) -> SolveResult:
    """Solve targets (T, 3) in order, each warm-started from the previous solution.

    q0: (n,) rad, the solution before the first target.  The key of step t is
    ``fold_in(key, t)``.  Returns a :class:`SolveResult` with a leading T axis.
    Pure and unjitted (compose it into larger programs); see :func:`tracker`.
    """
    def body(q_prev, inp):
        t, target = inp
        res = solver.solve(Problem(chain, target, q_prev), jax.random.fold_in(key, t), params)
        return res.q, res

    _, out = jax.lax.scan(body, q0, (jnp.arange(targets.shape[0]), targets))
    return out


def tracker(solver: Solver, *, batched: bool = False):
    """Jitted :func:`track` for ``solver``; ``batched`` vmaps over trajectories
    (targets (B, T, 3), q0 (B, n), keys (B,)), sharing chain and params."""
    def build():
        def run(chain, targets, q0, key, params):
            return track(solver, chain, targets, q0, key, params)
        if batched:
            run = jax.vmap(run, in_axes=(None, 0, 0, 0, None))
        return jax.jit(run)

    return cached(("tracker", solver.key, batched), build)
