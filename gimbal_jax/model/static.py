"""Trace-time specialisation on values known when a function is traced.

``sim.batch.run_batch`` compiles case fields that are equal in every case in as
constants, so inside the traced program they are concrete arrays, not tracers.
Where such a value switches a term off (a zero amplitude, a hard-friction flag)
the term is skipped at trace time instead of computed and multiplied by zero —
XLA cannot fold ``0 * x`` for floats itself.  Skipping only ever drops exact
zeros, so results are unchanged; with a traced (per-case) value the term stays.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

# the known-value tests: one copy, in the lowest layer (JAX-free, shared with components/)
from ..components.xp import concrete, is_zero

__all__ = ["barrier_traced", "batched_like", "concrete", "diff", "is_zero", "known_scalar",
           "mul", "total"]


def known_scalar(x):
    """``x`` as a Python float when it is a scalar known at trace time (a Python
    number, a NumPy scalar or 0-d array, a concrete jax scalar), else None."""
    if isinstance(x, (int, float)):
        return float(x)
    if isinstance(x, jax.core.Tracer) or np.ndim(x) != 0:
        return None
    v = concrete(x)
    return None if v is None else float(v)


def mul(a, b):
    """a·b, with known zeros and ones dropped at trace time (component-list code:
    a coordinate axis or a diagonal inertia is mostly exact 0s and 1s, and XLA
    cannot fold ``0 * x`` for floats).  Exact: 0·x is 0 and 1·x is x for finite x
    (only the sign of a zero product and NaN·0 differ)."""
    ka, kb = known_scalar(a), known_scalar(b)
    if ka == 0.0 or kb == 0.0:
        return 0.0
    if ka == 1.0:
        return b
    if kb == 1.0:
        return a
    return a * b


def total(terms):
    """Σ terms left to right (the order of Python's ``sum``), skipping known zeros;
    0.0 when every term is a known zero."""
    out = None
    for t in terms:
        if known_scalar(t) == 0.0:
            continue
        out = t if out is None else out + t
    return 0.0 if out is None else out


def diff(a, b):
    """a − b, a known-zero side dropped at trace time (see :func:`mul`)."""
    if known_scalar(b) == 0.0:
        return a
    if known_scalar(a) == 0.0:
        return -b
    return a - b


def barrier_traced(tree):
    """``lax.optimization_barrier`` over the traced leaves of ``tree``; leaves known at
    trace time (numbers, NumPy arrays) pass through, still known."""
    leaves, treedef = jax.tree.flatten(tree)
    idx = [i for i, x in enumerate(leaves) if isinstance(x, jax.core.Tracer)]
    if idx:
        out = jax.lax.optimization_barrier([leaves[i] for i in idx])
        for i, x in zip(idx, out):
            leaves[i] = x
    return jax.tree.unflatten(treedef, leaves)


def batched_like(tree, anchor):
    """``tree`` unchanged in value, but data-dependent on ``anchor`` (an array).

    For the initial carry of a ``lax.scan`` inside a function that is vmapped at the
    edge (``simulate``, ``plant_step_info``).  A carry leaf that starts as a constant
    (zeros) but is batched after one step makes JAX's scan batching rule trace the
    body again with that leaf batched — once per such pass and per nesting level,
    a third of the closed loop's tracing.  Here every leaf depends on ``anchor``
    through ``where(isnan(anchor) & False, x, x)``: exactly ``x``, folded away by
    XLA, yet batched wherever ``anchor`` is, so each scan is batched in one pass.
    """
    never = jnp.any(jnp.isnan(anchor)) & False
    return jax.tree.map(lambda x: jnp.where(never, x, x), tree)
