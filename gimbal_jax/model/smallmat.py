"""Small dense linear algebra written elementwise (n ≤ 3 joints).

Batched LAPACK calls and ``dot_general`` on 2×2 / 3×3 matrices are slow on a
CPU under vmap (one tiny kernel per matrix); the closed forms below are plain
multiply–adds that XLA fuses across the whole batch.  Larger n falls back to
``jnp.linalg``.
"""
from __future__ import annotations

import jax.numpy as jnp


def matvec(A: jnp.ndarray, x: jnp.ndarray) -> jnp.ndarray:
    """A (n, n) @ x (n,) as an elementwise product and a row sum."""
    return jnp.sum(A * x[None, :], axis=-1)


def inv_components(A: list) -> list:
    """Inverse of a small n×n matrix given as nested lists of arrays (n ≤ 3),
    by the adjugate; returns nested lists.  Keeps every entry a separate
    elementwise expression (no stacked (…, n, n) array inside a fusion)."""
    n = len(A)
    if n == 1:
        return [[1.0 / A[0][0]]]
    if n == 2:
        r = 1.0 / (A[0][0] * A[1][1] - A[0][1] * A[1][0])
        return [[A[1][1] * r, -A[0][1] * r], [-A[1][0] * r, A[0][0] * r]]
    if n == 3:
        cof = [[A[(i + 1) % 3][(j + 1) % 3] * A[(i + 2) % 3][(j + 2) % 3]
                - A[(i + 1) % 3][(j + 2) % 3] * A[(i + 2) % 3][(j + 1) % 3]
                for j in range(3)] for i in range(3)]
        r = 1.0 / (A[0][0] * cof[0][0] + A[0][1] * cof[0][1] + A[0][2] * cof[0][2])
        return [[cof[j][i] * r for j in range(3)] for i in range(3)]
    M = jnp.linalg.inv(jnp.stack([jnp.stack(row, axis=-1) for row in A], axis=-2))  # n > 3
    return [[M[..., i, j] for j in range(n)] for i in range(n)]
