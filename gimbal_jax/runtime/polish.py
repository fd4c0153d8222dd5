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
    """(r 3-tuple, J as n columns of 3-tuples, pointing error rad) at q.

    ∂LOS/∂q_j and ∂C/∂q_j (= ω_j × LOS and ω_j × (C − P_j)) in closed form
    (:meth:`FastChain.ray_jacobian`)."""
    cam, los, dcs, dls = fc.ray_jacobian(q)
    d = (target[0] - cam[0], target[1] - cam[1], target[2] - cam[2])
    dist = max(math.hypot(*d), 1e-30)
    u = (d[0] / dist, d[1] / dist, d[2] / dist)
    r = (los[0] - u[0], los[1] - u[1], los[2] - u[2])
    cols = []
    for dc, dl in zip(dcs, dls):
        k = u[0] * dc[0] + u[1] * dc[1] + u[2] * dc[2]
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
    if n == 2:
        return _lm_step2(fc, target, q, err, lam)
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


def _lm_step2(fc: FastChain, target, q, err: float, lam: float):
    """:func:`lm_step` for two joints, written out (the operations of
    :func:`residual_jacobian` and :func:`solve_small`, on the closed-form Jacobian)."""
    (cx, cy, cz, lx, ly, lz, ax, ay, az, bx, by, bz,
     ex, ey, ez, gx, gy, gz) = fc._jac_fn(q)        # camera, LOS, ∂C/∂q_0,1, ∂LOS/∂q_0,1
    dx, dy, dz = target[0] - cx, target[1] - cy, target[2] - cz
    dist = max(math.hypot(dx, dy, dz), 1e-30)
    ux, uy, uz = dx / dist, dy / dist, dz / dist
    r0, r1, r2 = lx - ux, ly - uy, lz - uz
    k = ux * ax + uy * ay + uz * az
    p0, p1, p2 = (ex + (ax - k * ux) / dist, ey + (ay - k * uy) / dist,
                  ez + (az - k * uz) / dist)
    k = ux * bx + uy * by + uz * bz
    k0, k1, k2 = (gx + (bx - k * ux) / dist, gy + (by - k * uy) / dist,
                  gz + (bz - k * uz) / dist)
    a00 = p0 * p0 + p1 * p1 + p2 * p2
    a01 = p0 * k0 + p1 * k1 + p2 * k2
    a10 = k0 * p0 + k1 * p1 + k2 * p2
    a11 = k0 * k0 + k1 * k1 + k2 * k2
    g0 = p0 * r0 + p1 * r1 + p2 * r2
    g1 = k0 * r0 + k1 * r1 + k2 * r2
    a = a00 + lam * (a00 + 1e-9)
    dd = a11 + lam * (a11 + 1e-9)
    det = a * dd - a01 * a10
    try:
        d0 = (dd * g0 - a01 * g1) / det
        d1 = (a * g1 - a10 * g0) / det
    except ZeroDivisionError:
        d0 = d1 = math.nan
    isfinite = math.isfinite
    ok = False
    if isfinite(d0) and isfinite(d1):
        lo, hi = fc.lo, fc.hi
        q_new = [min(max(q[0] - d0, lo[0]), hi[0]), min(max(q[1] - d1, lo[1]), hi[1])]
        if isfinite(q_new[0]) and isfinite(q_new[1]):
            err_new = fc.error(q_new, target)
            ok = isfinite(err_new) and err_new < err
    if ok:
        q, err, lam = q_new, err_new, lam * 0.3
    else:
        lam = lam * 10.0
    return q, err, min(max(lam, 1e-12), 1e8), ok


def lm_polish(fc: FastChain, target, q, steps: int, lam0: float = 1e-3, floor: float = 0.0,
              err: float | None = None, tol: float = 0.0):
    """At most ``steps`` LM iterations from q (fewer once error ≤ floor).

    Returns (q list, error rad, steps until the error first fell to ``tol`` rad): 0 when
    it already was, ``steps`` when it never did, as the JAX hybrid counts its polish
    (``first_below`` of the step history); a stop at ``floor`` < ``tol`` before the
    tolerance was met counts as ``steps``.  err: the pointing error of q if the caller
    has it (else computed here).
    """
    q = [float(v) for v in q]
    if err is None:
        err = fc.error(q, target)
    met = err <= tol
    to_tol = 0 if met else steps
    lam = lam0
    for k in range(steps):
        if err <= floor:
            break
        q, err, lam, _ = lm_step(fc, target, q, err, lam)
        if not met and err <= tol:
            met, to_tol = True, k + 1
    return q, err, to_tol
