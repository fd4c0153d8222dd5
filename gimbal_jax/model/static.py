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
from jax.errors import ConcretizationTypeError, TracerArrayConversionError


def concrete(x):
    """``x`` as a NumPy array when it is known at trace time, else None."""
    try:
        return np.asarray(x)
    except (TracerArrayConversionError, ConcretizationTypeError):  # a tracer
        return None


def is_zero(x) -> bool:
    """True when ``x`` is known at trace time and every entry is 0."""
    v = concrete(x)
    return v is not None and not np.any(v)


def static_flag(x):
    """True/False when ``x`` (a 0/1 flag) is known at trace time, else None."""
    v = concrete(x)
    return None if v is None else bool(np.all(v > 0.5))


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
