"""Exact closed-form IK of a two-axis gimbal with parallax offsets, once for NumPy and
``jax.numpy`` (the JAX solver ``solvers/analytic.py`` and the NumPy closed-loop twin
``twin/closed_loop.py`` both call :func:`closed_form_ik`).

Frames and symbols as in docs/conventions.md: a1, o1 the azimuth axis and origin in
the base; a2, o2 the elevation axis and origin in the azimuth frame; c, l the camera
centre and LOS in the elevation frame; r = T − o1 for a target T (base frame, m).

1. Azimuth.  The LOS is ⊥ a2, so the target's a2-component in the azimuth frame
   must equal the lateral offset e = (o2 + c)·a2.  With Rodrigues,
   r·Rot(a1, q1)a2 = A cos q1 + B sin q1 + (a1·a2)(a1·r), where
   A = r·a2 − (a1·a2)(a1·r), B = r·(a1 × a2); hence
   q1 = atan2(B, A) ± atan2(√(ρ² − K²), K),  ρ = √(A² + B²),
   K = e − (a1·a2)(a1·r).   ρ < |K|: the target is inside the offset circle.
2. Elevation.  With u = Rot(a1, −q1) r − o2 and the in-plane basis (l, m = a2 × l),
   Rot(a2, q2)(c + s l) = u gives w = c·l + s = √(u_l² + u_m² − c_m²) and
   q2 = atan2(u_m, u_l) − atan2(c_m, w), with s = w − c·l > 0 (target ahead).

Both azimuth branches and their ±2π copies are tried; the admissible one (inside the
limits) nearest the previous solution wins.  This works for non-orthogonal axes too;
it needs the LOS ⊥ the elevation axis (``solvers.analytic.check_supported``).
"""
from __future__ import annotations

import math

from ..status import Status
from .xp import resolve

__all__ = ["closed_form_ik"]


def _rodrigues(axis, angle, xp):
    """(3, 3) rotation about unit ``axis`` (3,) by ``angle`` rad: R = cI + s[a]× + (1 − c)aaᵀ."""
    x, y, z = axis[0], axis[1], axis[2]
    c, s = xp.cos(angle), xp.sin(angle)
    C = 1.0 - c
    return xp.stack([xp.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s]),
                     xp.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s]),
                     xp.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C])])


def closed_form_ik(origins, axes, limits, cam_origin, cam_los, target, q_prev, xp=None):
    """Closed-form IK for one target.

    origins, axes: (2, 3) (m; unit); limits (2, 2) rad [lo, hi]; cam_origin (3,) m;
    cam_los (3,) unit; target (3,) m, base frame; q_prev (2,) rad.
    Returns ``(q (2,) rad, status () int32 Status code)``; q is finite and inside
    the limits.
    """
    xp = resolve(xp, origins, target, q_prev)
    dt = origins.dtype
    finite = xp.all(xp.isfinite(target))
    target = xp.where(finite, target, origins[0] + xp.asarray([1.0, 0.0, 0.0], dtype=dt))
    q_prev = xp.where(xp.isfinite(q_prev), q_prev, 0.0).astype(dt)
    lo, hi = limits[:, 0], limits[:, 1]
    a1, a2 = axes[0], axes[1]
    o2, c, l = origins[1], cam_origin, cam_los

    r = target - origins[0]
    cos12 = xp.dot(a1, a2)
    r_a1 = xp.dot(a1, r)
    A = xp.dot(r, a2) - cos12 * r_a1
    B = xp.dot(r, xp.cross(a1, a2))
    K = xp.dot(o2 + c, a2) - cos12 * r_a1
    rho = xp.hypot(A, B)
    scale = xp.maximum(xp.linalg.norm(r), xp.asarray(1e-30, dtype=dt))
    tol = 64 * xp.finfo(dt).eps * scale
    singular = rho <= tol
    # Inside the offset circle (also on the azimuth axis when there is a lateral
    # offset: no azimuth reaches it); |K| within rounding of rho is the tangent case.
    inside = xp.abs(K) > rho + tol
    phi = xp.arctan2(B, A)
    half = xp.arctan2(xp.sqrt(xp.maximum((rho - K) * (rho + K), 0.0)), K)
    q1_branches = xp.stack([phi + half, phi - half])
    q1_branches = xp.where(singular, q_prev[0], q1_branches)

    m = xp.cross(a2, l)
    c_l, c_m = xp.dot(c, l), xp.dot(c, m)
    q2_list, ahead_list = [], []
    for b in range(2):                      # step 2 on each azimuth branch
        u = _rodrigues(a1, -q1_branches[b], xp) @ r - o2
        u_l, u_m = xp.dot(u, l), xp.dot(u, m)
        w2 = u_l * u_l + u_m * u_m - c_m * c_m
        w = xp.sqrt(xp.maximum(w2, 0.0))
        ahead_list.append((w2 >= 0) & (w > c_l))
        q2_list.append(xp.arctan2(u_m, u_l) - xp.arctan2(c_m, w))
    q2_branches, ahead = xp.stack(q2_list), xp.stack(ahead_list)

    # Candidates: 2 branches × 3 azimuth copies × 3 elevation copies (±2π).
    two_pi = xp.asarray(2 * math.pi, dtype=dt)
    wrap = xp.asarray([-1.0, 0.0, 1.0], dtype=dt) * two_pi
    base1 = xp.mod(q1_branches + math.pi, two_pi) - math.pi
    base2 = xp.mod(q2_branches + math.pi, two_pi) - math.pi
    cand1 = base1[:, None, None] + wrap[None, :, None] + 0 * wrap[None, None, :]
    cand2 = base2[:, None, None] + 0 * wrap[None, :, None] + wrap[None, None, :]
    ok_branch = xp.broadcast_to(ahead[:, None, None], cand1.shape).reshape(-1)
    cand = xp.stack([cand1, cand2], axis=-1).reshape(-1, 2)
    violation = xp.sum(xp.maximum(lo - cand, 0.0) + xp.maximum(cand - hi, 0.0), axis=-1)
    inlim = violation <= 0.0
    dist = xp.sum(xp.abs(cand - q_prev), axis=-1)
    # Lexicographic preference: reachable branch, inside limits, least violation, nearest.
    big = xp.asarray(1e6, dtype=dt)
    cost = (xp.where(ok_branch, 0.0, 4 * big) + xp.where(inlim, 0.0, 2 * big)
            + xp.where(inlim, 0.0, violation * 100.0) + xp.minimum(dist, big / 2))
    best = xp.argmin(cost)
    q = xp.clip(cand[best], lo, hi)
    any_ok = xp.any(ok_branch)
    status = xp.where(inlim[best], int(Status.OK), int(Status.CLAMPED))
    status = xp.where(singular, int(Status.SINGULAR), status)
    status = xp.where(inside | ~any_ok, int(Status.UNREACHABLE), status)
    q = xp.where(finite, q, xp.clip(q_prev, lo, hi))
    status = xp.where(finite, status, int(Status.INVALID))
    return q, status.astype(xp.int32)
