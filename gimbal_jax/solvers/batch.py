"""Batched solving: one ``jit(vmap(solver.solve))`` per solver configuration.

:func:`solve_batch` compiles a concrete chain into the program as constants (one
program per chain value, as the batch runner does with the plant leaves shared by
every case): the known zeros and ones of coordinate axes and zero offsets then drop
out at trace time (``model/static.py``), and XLA folds the rest.  Measured on the
2-core CPU, 8 targets, float64: the hybrid lowers + compiles in 3.2 s instead of
5.1 s (3,822 optimised HLO ops instead of 9,408), FABRIK in 0.9 s instead of 2.1 s;
2,000 targets, float32, timed in turn in one process: hybrid 160k vs 127k solves/s,
DLS 99k vs 66k, DE 33k vs 32k (its population objective has little to fold).
A traced chain (inside ``jit``, under ``grad`` with respect to the geometry) or a
batch of chains keeps the generic program, :func:`batched_solve`.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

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


def is_traced(chain: Chain) -> bool:
    """Whether any leaf of the chain is a tracer (inside jit, grad, vmap …)."""
    return any(isinstance(x, jax.core.Tracer) for x in jax.tree.leaves(chain))


def concrete_chain(chain: Chain) -> Chain | None:
    """The chain with NumPy leaves when every leaf is concrete; None when one is traced."""
    return None if is_traced(chain) else jax.tree.map(np.asarray, chain)


def specialised_solve(solver: Solver, chain: Chain, *, params_batched: bool = False):
    """``jit(vmap(solve))`` with ``chain`` (concrete) compiled in as constants.

    Signature of the returned function: ``(targets (N,3), q_prev (N,n), keys (N,),
    params)``; cached per solver configuration and chain value (dtype, shape, bytes).
    """
    fixed = concrete_chain(chain)
    if fixed is None:
        raise ValueError("specialised_solve needs a concrete chain, got a traced one: "
                         "use batched_solve inside jit")
    value = tuple((a.dtype.str, a.shape, a.tobytes()) for a in fixed)

    def build():
        def one(target, q_prev, key, params):
            return solver.solve(Problem(fixed, target, q_prev), key, params)

        return jax.jit(jax.vmap(one, in_axes=(0, 0, 0, 0 if params_batched else None)))

    return cached(("solve_batch", solver.key, params_batched, "chain", value), build)


def solve_batch(solver: Solver, chain: Chain, targets, q_prev=None, *, seed: int = 0,
                keys=None, params=None, params_batched: bool = False,
                chain_batched: bool = False) -> SolveResult:
    """Solve IK for a batch of targets.

    targets: (N, 3) m, base frame;  q_prev: (N, n) rad (zeros if None)
    keys: (N,) PRNG keys, or derived from ``seed`` (one per target, ``fold_in``)
    params: the solver's parameter pytree (defaults if None); with
    ``params_batched`` every leaf has a leading N axis (a parameter sweep).
    Returns a :class:`SolveResult` whose fields have a leading N axis.

    A concrete chain is compiled in (:func:`specialised_solve`: one program per chain
    value); a traced chain, or ``chain_batched`` (leading N axis on every leaf), runs
    the generic :func:`batched_solve`.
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
    if not chain_batched and not is_traced(chain):
        fn = specialised_solve(solver, chain, params_batched=params_batched)
        return fn(targets, q_prev, keys, params)
    fn = batched_solve(solver, params_batched=params_batched, chain_batched=chain_batched)
    return fn(chain, targets, q_prev, keys, params)
