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


def inv(A: jnp.ndarray) -> jnp.ndarray:
    """Inverse of a small (n, n) matrix by the adjugate (Cramer), n ≤ 3."""
    n = A.shape[-1]
    if n == 1:
        return 1.0 / A
    if n == 2:
        a, b, c, d = A[0, 0], A[0, 1], A[1, 0], A[1, 1]
        r = 1.0 / (a * d - b * c)
        return jnp.stack([jnp.stack([d * r, -b * r]), jnp.stack([-c * r, a * r])])
    if n == 3:
        m = [[A[i, j] for j in range(3)] for i in range(3)]
        cof = [[m[(i + 1) % 3][(j + 1) % 3] * m[(i + 2) % 3][(j + 2) % 3]
                - m[(i + 1) % 3][(j + 2) % 3] * m[(i + 2) % 3][(j + 1) % 3]
                for j in range(3)] for i in range(3)]
        det = m[0][0] * cof[0][0] + m[0][1] * cof[0][1] + m[0][2] * cof[0][2]
        r = 1.0 / det
        return jnp.stack([jnp.stack([cof[j][i] * r for j in range(3)]) for i in range(3)])
    return jnp.linalg.inv(A)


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
    import jax.numpy as jnp_  # larger n: stack, invert, unstack
    M = jnp_.linalg.inv(jnp_.stack([jnp_.stack(row, axis=-1) for row in A], axis=-2))
    return [[M[..., i, j] for j in range(n)] for i in range(n)]
