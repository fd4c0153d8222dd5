"""A cheap counter-based generator for the inner loops of the population methods.

``jax.random``'s default generator costs more than the whole IK objective on a
CPU (docs/conventions.md#performance-rules), so the per-generation random numbers are an
integer hash of (lane seed, generation, member, slot): the "lowbias32" 32-bit
finaliser (two multiply–xorshift rounds), applied twice.  Each lane's seed
comes from its JAX key once, so results are still fully determined by the key.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..components import rng as _shared


def lane_seed(key) -> jnp.ndarray:
    """A uint32 seed from a JAX key (one call per solve)."""
    return jax.random.bits(key, (), jnp.uint32)


def uniform(seed: jnp.ndarray, stream: int | jnp.ndarray, shape: tuple[int, ...],
            dtype=jnp.float32) -> jnp.ndarray:
    """Uniform [0, 1) numbers of ``shape`` for counter ``stream`` (e.g. the generation);
    the shared generator of components/rng.py."""
    return _shared.uniform(jnp.asarray(seed), stream, shape, dtype, jnp)


def normal(seed, stream, shape, dtype=jnp.float32) -> jnp.ndarray:
    """Standard normal numbers (Box–Muller on two uniform streams)."""
    return _shared.normal(jnp.asarray(seed), stream, shape, dtype, jnp)
