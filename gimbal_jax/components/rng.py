"""Counter-based hash generator, once for NumPy and ``jax.numpy``.

Random numbers are an integer hash of (seed, stream, counter): the "lowbias32"
32-bit finaliser (two multiply–xorshift rounds), applied twice.  The same seed
and stream give bit-identical uint32 words under NumPy and JAX, so the NumPy
runtime draws exactly the simulator's S2 torques, initial conditions and noise.
``jax.random`` costs more than the IK objective on a CPU
(docs/conventions.md#performance-rules); this costs a few integer ops per number.
"""
from __future__ import annotations

import numpy as np

from .xp import resolve

__all__ = ["hash_bits", "uniform", "normal"]

_M1, _M2, _GOLD = 0x7FEB352D, 0x846CA68B, 0x9E3779B9


def _mix(x, xp):
    u = lambda c: xp.asarray(c, dtype=xp.uint32)
    x = x ^ (x >> u(16))
    x = x * u(_M1)
    x = x ^ (x >> u(15))
    x = x * u(_M2)
    return x ^ (x >> u(16))


def hash_bits(seed, stream, shape: tuple[int, ...], xp=None):
    """uint32 words of ``shape`` for (seed, stream); seed, stream: integer scalars."""
    xp = resolve(xp, seed, stream)
    n = 1
    for s in shape:
        n *= s
    with np.errstate(over="ignore"):  # uint32 arithmetic wraps, by design
        counter = xp.reshape(xp.arange(n, dtype=xp.uint32), tuple(shape))
        s = xp.asarray(seed).astype(xp.uint32) + xp.asarray(_GOLD, dtype=xp.uint32) * (
            xp.asarray(stream).astype(xp.uint32) + xp.asarray(1, dtype=xp.uint32))
        return _mix(counter ^ _mix(s, xp), xp)


def uniform(seed, stream, shape: tuple[int, ...], dtype=None, xp=None):
    """Uniform numbers in [0, 1) of ``shape`` (24 high bits: exact in float32 and 64)."""
    xp = resolve(xp, seed, stream)
    dtype = xp.float32 if dtype is None else dtype
    x = hash_bits(seed, stream, shape, xp)
    # the 24 bits fit an int32: converting through it is exact and, unlike uint32 →
    # float (no such instruction on x86 before AVX-512), one vector instruction
    top = (x >> xp.asarray(8, dtype=xp.uint32)).astype(xp.int32)
    return top.astype(dtype) * xp.asarray(2.0 ** -24, dtype)


def normal(seed, stream, shape: tuple[int, ...], dtype=None, xp=None):
    """Standard normal numbers (Box–Muller on two uniform streams)."""
    xp = resolve(xp, seed, stream)
    u = uniform(seed, stream, (2,) + tuple(shape), dtype, xp)
    r = xp.sqrt(-2.0 * xp.log1p(-u[0]))  # 1 − u in (0, 1]
    return r * xp.cos(2.0 * np.pi * u[1])
