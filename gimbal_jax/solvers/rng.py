"""A cheap counter-based generator for the inner loops of the population methods.

``jax.random``'s default generator costs more than the whole IK objective on a
CPU (DESIGN.md performance notes), so the per-generation random numbers are an
integer hash of (lane seed, generation, member, slot): the "lowbias32" 32-bit
finaliser (two multiply–xorshift rounds), applied twice.  Each lane's seed
comes from its JAX key once, so results are still fully determined by the key.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

_M1 = jnp.uint32(0x7FEB352D)
_M2 = jnp.uint32(0x846CA68B)
_GOLD = jnp.uint32(0x9E3779B9)


def _mix(x: jnp.ndarray) -> jnp.ndarray:
    x = x ^ (x >> 16)
    x = x * _M1
    x = x ^ (x >> 15)
    x = x * _M2
    return x ^ (x >> 16)


def lane_seed(key) -> jnp.ndarray:
    """A uint32 seed from a JAX key (one call per solve)."""
    return jax.random.bits(key, (), jnp.uint32)


def uniform(seed: jnp.ndarray, stream: int | jnp.ndarray, shape: tuple[int, ...],
            dtype=jnp.float32) -> jnp.ndarray:
    """Uniform [0, 1) numbers of ``shape`` for counter ``stream`` (e.g. the generation)."""
    n = 1
    for s in shape:
        n *= s
    counter = jnp.arange(n, dtype=jnp.uint32).reshape(shape)
    x = _mix(counter ^ _mix(seed + _GOLD * (jnp.asarray(stream).astype(jnp.uint32) + 1)))
    # 24 high bits → float in [0, 1), exact in float32 and float64
    return (x >> 8).astype(dtype) * jnp.asarray(2.0 ** -24, dtype)


def normal(seed, stream, shape, dtype=jnp.float32) -> jnp.ndarray:
    """Standard normal numbers (Box–Muller on two uniform streams)."""
    u = uniform(seed, stream, (2,) + tuple(shape), dtype)
    r = jnp.sqrt(-2.0 * jnp.log1p(-u[0]))  # 1 - u in (0, 1]
    return r * jnp.cos(2.0 * jnp.pi * u[1])
