"""Joint-limit (box) handling rules for population methods.

``reinit`` re-draws an out-of-bounds component uniformly inside its limits
(docs/conventions.md#performance-rules: removed every trapped target for DE at
no extra cost);
``reflect`` mirrors it back across the violated bound; ``midpoint`` puts it
half-way between the parent and the bound (bounce-back); ``clip`` clamps.
"""
from __future__ import annotations

import jax.numpy as jnp

from ..names import BOUND_RULES  # noqa: E402


def apply_bounds(rule: str, x: jnp.ndarray, parent: jnp.ndarray, lo: jnp.ndarray,
                 hi: jnp.ndarray, u: jnp.ndarray) -> jnp.ndarray:
    """Bring trial vectors x inside [lo, hi] (broadcastable to x); u: uniforms shaped like x."""
    if rule == "clip":
        return jnp.clip(x, lo, hi)
    if rule == "reinit":
        out = (x < lo) | (x > hi)
        return jnp.where(out, lo + u * (hi - lo), x)
    if rule == "reflect":
        width = hi - lo
        y = jnp.mod(x - lo, 2.0 * width)
        y = jnp.where(y > width, 2.0 * width - y, y)
        return jnp.clip(lo + y, lo, hi)
    if rule == "midpoint":
        x = jnp.where(x < lo, 0.5 * (parent + lo), x)
        x = jnp.where(x > hi, 0.5 * (parent + hi), x)
        return jnp.clip(x, lo, hi)
    raise ValueError(f"unknown bound rule {rule!r}; expected one of {BOUND_RULES}")
