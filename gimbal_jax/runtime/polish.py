"""NumPy twin of :mod:`gimbal_jax.solvers.least_squares` (Levenberg–Marquardt polish).

Residual r(q) = LOS(q) − (T − C(q)) / |T − C(q)| (3,).  Analytic Jacobian
(with ω_j = R_j a_j the world axis of joint j, P_j its origin, u = d/|d|):
∂r/∂q_j = ω_j × LOS + (I − u uᵀ)(ω_j × (C − P_j)) / |d|.
Step (Marquardt 1963): (JᵀJ + λ (diag(JᵀJ) + 1e-9 I)) δ = −Jᵀr, clamped to the
limits; accepted if the pointing error falls (λ ×0.3), else rejected (λ ×10),
λ kept in [1e-12, 1e8].  Scalar math; the n×n system by Gaussian elimination
with partial pivoting (n is 2 or 3).  Unlike the JAX twin (a fixed-length
scan), :func:`lm_polish` stops once the error is ≤ ``floor``.  The solver uses
``POLISH_FLOOR`` = 1e-9 rad, four orders of magnitude below one encoder count
of the paper's hardware at the load (2π / (4096 CPR · 4 · 14:1) ≈ 2.7e-5 rad);
with ``floor=0`` (the self-test) it runs every step, like the JAX solver.
"""
from __future__ import annotations

import math

from .kinematics import FastChain, angle3

__all__ = ["POLISH_FLOOR", "lm_polish", "lm_step", "residual_jacobian", "solve_small"]

POLISH_FLOOR = 1e-9


def residual_jacobian(fc: FastChain, q, target):
    """(r 3-tuple, J as n columns of 3-tuples, pointing error rad) at q."""
    pos, rots, cam, los = fc.frames(q)
    d = (target[0] - cam[0], target[1] - cam[1], target[2] - cam[2])
    dist = max(math.hypot(*d), 1e-30)
    u = (d[0] / dist, d[1] / dist, d[2] / dist)
    r = (los[0] - u[0], los[1] - u[1], los[2] - u[2])
    cols = []
    for j in range(fc.n):
        R, a = rots[j], fc.axes[j]
        w = (R[0] * a[0] + R[1] * a[1] + R[2] * a[2], R[3] * a[0] + R[4] * a[1] + R[5] * a[2],
             R[6] * a[0] + R[7] * a[1] + R[8] * a[2])
        p = pos[j]
        v = (cam[0] - p[0], cam[1] - p[1], cam[2] - p[2])
        dc = (w[1] * v[2] - w[2] * v[1], w[2] * v[0] - w[0] * v[2], w[0] * v[1] - w[1] * v[0])
        k = u[0] * dc[0] + u[1] * dc[1] + u[2] * dc[2]
        dl = (w[1] * los[2] - w[2] * los[1], w[2] * los[0] - w[0] * los[2],
              w[0] * los[1] - w[1] * los[0])
        cols.append((dl[0] + (dc[0] - k * u[0]) / dist, dl[1] + (dc[1] - k * u[1]) / dist,
                     dl[2] + (dc[2] - k * u[2]) / dist))
    return r, cols, angle3(los, d)


def solve_small(A, b):
    """x with A x = b for a small dense system (lists); Gaussian elimination, partial pivoting."""
    n = len(b)
    if n == 2:  # Cramer's rule
        (a, bb), (c, dd) = A
        det = a * dd - bb * c
        return [(dd * b[0] - bb * b[1]) / det, (a * b[1] - c * b[0]) / det]
    M = [list(row) + [b[i]] for i, row in enumerate(A)]
    for k in range(n):
        p = max(range(k, n), key=lambda i: abs(M[i][k]))
        M[k], M[p] = M[p], M[k]
        for i in range(k + 1, n):
            f = M[i][k] / M[k][k]
            for j in range(k, n + 1):
                M[i][j] -= f * M[k][j]
    x = [0.0] * n
    for i in range(n - 1, -1, -1):
        x[i] = (M[i][n] - sum(M[i][j] * x[j] for j in range(i + 1, n))) / M[i][i]
    return x


def lm_step(fc: FastChain, target, q, err: float, lam: float):
    """One damped Gauss–Newton step; returns (q, err, lam, accepted)."""
    n = fc.n
    r, cols, _ = residual_jacobian(fc, q, target)
    JtJ = [[ci[0] * cj[0] + ci[1] * cj[1] + ci[2] * cj[2] for cj in cols] for ci in cols]
    g = [ci[0] * r[0] + ci[1] * r[1] + ci[2] * r[2] for ci in cols]
    A = [[JtJ[i][j] + (lam * (JtJ[i][i] + 1e-9) if i == j else 0.0) for j in range(n)]
         for i in range(n)]
    try:
        delta = solve_small(A, g)
    except ZeroDivisionError:
        delta = [math.nan] * n
    q_new = [min(max(q[i] - delta[i], fc.lo[i]), fc.hi[i]) if math.isfinite(delta[i])
             else math.nan for i in range(n)]
    err_new = fc.error(q_new, target) if all(map(math.isfinite, q_new)) else math.nan
    ok = math.isfinite(err_new) and err_new < err
    if ok:
        q, err, lam = q_new, err_new, lam * 0.3
    else:
        lam = lam * 10.0
    return q, err, min(max(lam, 1e-12), 1e8), ok


def lm_polish(fc: FastChain, target, q, steps: int, lam0: float = 1e-3, floor: float = 0.0):
    """At most ``steps`` LM iterations from q (fewer once error ≤ floor); (q list, error rad)."""
    q = [float(v) for v in q]
    err = fc.error(q, target)
    lam = lam0
    for _ in range(steps):
        if err <= floor:
            break
        q, err, lam, _ = lm_step(fc, target, q, err, lam)
    return q, err
