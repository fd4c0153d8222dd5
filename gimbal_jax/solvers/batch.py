"""Batched solving: one ``jit(vmap(solver.solve))`` per solver configuration."""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model.chain import Chain
from ..compiled import cached
from .base import Problem, Solver, SolveResult


def batched_solve(solver: Solver, *, params_batched: bool = False,
                  chain_batched: bool = False):
    """The jitted, vmapped ``solve`` of ``solver`` (cached per static configuration).

    Signature of the returned function:
    ``(chain, targets (N,3), q_prev (N,n), keys (N,2 uint32 or key array), params)``.
    """
    def build():
        def one(chain, target, q_prev, key, params):
            return solver.solve(Problem(chain, target, q_prev), key, params)

        axes = (0 if chain_batched else None, 0, 0, 0, 0 if params_batched else None)
        return jax.jit(jax.vmap(one, in_axes=axes))

    return cached(("solve_batch", solver.key, params_batched, chain_batched), build)


def solve_batch(solver: Solver, chain: Chain, targets, q_prev=None, *, seed: int = 0,
                keys=None, params=None, params_batched: bool = False,
                chain_batched: bool = False) -> SolveResult:
    """Solve IK for a batch of targets.

    targets: (N, 3) m, base frame;  q_prev: (N, n) rad (zeros if None)
    keys: (N,) PRNG keys, or derived from ``seed`` (one per target, ``fold_in``)
    params: the solver's parameter pytree (defaults if None); with
    ``params_batched`` every leaf has a leading N axis (a parameter sweep).
    Returns a :class:`SolveResult` whose fields have a leading N axis.
    """
    dtype = chain.origins.dtype
    targets = jnp.asarray(targets, dtype)
    if targets.ndim != 2 or targets.shape[-1] != 3:
        raise ValueError(f"targets must have shape (N, 3), got {targets.shape}")
    n_targets = targets.shape[0]
    if q_prev is None:
        q_prev = jnp.zeros((n_targets, chain.n_joints), dtype)
    q_prev = jnp.asarray(q_prev, dtype)
    if q_prev.shape != (n_targets, chain.n_joints):
        raise ValueError(f"q_prev must have shape {(n_targets, chain.n_joints)}, "
                         f"got {q_prev.shape}")
    if keys is None:
        root = jax.random.key(seed)
        keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(n_targets))
    if params is None:
        params = solver.default_params()
    fn = batched_solve(solver, params_batched=params_batched, chain_batched=chain_batched)
    return fn(chain, targets, q_prev, keys, params)
