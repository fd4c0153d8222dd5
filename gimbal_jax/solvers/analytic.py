"""Exact closed-form IK for two-axis gimbals, parallax offsets included.

Derivation (frames and symbols as in DESIGN.md; a1, o1 azimuth axis/origin in
the base; a2, o2 elevation axis/origin in the azimuth frame; c, l camera
centre and LOS in the elevation frame; r = T − o1).

1. Azimuth.  The LOS is ⊥ a2, so the target's a2-component in the azimuth
   frame must equal the lateral offset e = (o2 + c)·a2.  With Rodrigues,
   r·Rot(a1, q1)a2 = A cos q1 + B sin q1 + (a1·a2)(a1·r), where
   A = r·a2 − (a1·a2)(a1·r), B = r·(a1 × a2); hence
   q1 = atan2(B, A) ± atan2(√(ρ² − K²), K),  ρ = √(A² + B²),
   K = e − (a1·a2)(a1·r).   ρ < |K|: the target is inside the offset circle.
2. Elevation.  With u = Rot(a1, −q1) r − o2 and the in-plane basis (l, m = a2 × l),
   Rot(a2, q2)(c + s l) = u gives w = c·l + s = √(u_l² + u_m² − c_m²) and
   q2 = atan2(u_m, u_l) − atan2(c_m, w), with s = w − c·l > 0 (target ahead).

Both azimuth branches and their ±2π copies are tried; the admissible one
(inside the limits) nearest the previous solution wins.  This works for
non-orthogonal axes too; it needs the LOS ⊥ the elevation axis — other
geometries get a clear error (use an iterative solver).
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ..model.chain import Chain
from ..model.geometry import pointing_error, rotation
from ..status import Status
from .base import Problem, Solver, SolveResult, stage_counts


class UnsupportedGeometry(ValueError):
    """The chain has no closed-form solution here; an iterative solver is needed."""


def check_supported(chain: Chain) -> None:
    """Raise :class:`UnsupportedGeometry` unless the closed form applies.

    Checked on concrete values (NumPy), once, outside jit.
    """
    if chain.n_joints != 2:
        raise UnsupportedGeometry(
            f"the analytic solver handles two-axis gimbals; this chain has "
            f"{chain.n_joints} joints (use --solver hybrid, fabrik, de or dls)")
    a1, a2 = np.asarray(chain.axes[0], float), np.asarray(chain.axes[1], float)
    los = np.asarray(chain.cam_los, float)
    if np.linalg.norm(np.cross(a1, a2)) < 1e-6:
        raise UnsupportedGeometry("azimuth and elevation axes are parallel: the gimbal "
                                  "cannot point in two directions")
    if abs(float(los @ a2)) > 1e-9:
        raise UnsupportedGeometry(
            f"camera LOS is not perpendicular to the elevation axis (los·axis = "
            f"{float(los @ a2):.3g}); this geometry needs an iterative solver "
            f"(use --solver hybrid, fabrik, de or dls)")


def analytic_ik(chain: Chain, target: jnp.ndarray, q_prev: jnp.ndarray):
    """Closed-form IK for one target.

    chain:  two-joint :class:`Chain` satisfying :func:`check_supported`
    target: (3,) m, base frame;  q_prev: (2,) rad
    Returns ``(q (2,) rad, status () int32)``; q is finite and inside the limits.
    """
    dt = chain.origins.dtype
    finite = jnp.all(jnp.isfinite(target))
    target = jnp.where(finite, target, chain.origins[0] + jnp.array([1.0, 0, 0], dt))
    q_prev = jnp.where(jnp.isfinite(q_prev), q_prev, 0.0).astype(dt)
    lo, hi = chain.limits[:, 0], chain.limits[:, 1]
    a1, a2 = chain.axes[0], chain.axes[1]
    o2, c, l = chain.origins[1], chain.cam_origin, chain.cam_los

    r = target - chain.origins[0]
    cos12 = jnp.dot(a1, a2)
    r_a1 = jnp.dot(a1, r)
    A = jnp.dot(r, a2) - cos12 * r_a1
    B = jnp.dot(r, jnp.cross(a1, a2))
    K = jnp.dot(o2 + c, a2) - cos12 * r_a1
    rho = jnp.hypot(A, B)
    scale = jnp.maximum(jnp.linalg.norm(r), jnp.asarray(1e-30, dt))
    eps = jnp.finfo(dt).eps
    tol = 64 * eps * scale
    singular = rho <= tol
    # Inside the offset circle (also on the azimuth axis when there is a lateral
    # offset: no azimuth reaches it); |K| within rounding of rho is the tangent case.
    inside = jnp.abs(K) > rho + tol
    phi = jnp.arctan2(B, A)
    half = jnp.arctan2(jnp.sqrt(jnp.maximum((rho - K) * (rho + K), 0.0)), K)
    q1_branches = jnp.stack([phi + half, phi - half])
    q1_branches = jnp.where(singular, q_prev[0], q1_branches)

    m = jnp.cross(a2, l)
    c_l, c_m = jnp.dot(c, l), jnp.dot(c, m)

    def elevation(q1):
        u = rotation(a1, -q1) @ r - o2
        u_l, u_m = jnp.dot(u, l), jnp.dot(u, m)
        w2 = u_l * u_l + u_m * u_m - c_m * c_m
        w = jnp.sqrt(jnp.maximum(w2, 0.0))
        ahead = (w2 >= 0) & (w > c_l)
        return jnp.arctan2(u_m, u_l) - jnp.arctan2(c_m, w), ahead

    q2_branches, ahead = jax.vmap(elevation)(q1_branches)

    # Candidates: 2 branches × 3 azimuth copies × 3 elevation copies (±2π).
    two_pi = jnp.asarray(2 * np.pi, dt)
    wrap = jnp.array([-1.0, 0.0, 1.0], dt) * two_pi
    base1 = jnp.mod(q1_branches + np.pi, two_pi) - np.pi
    base2 = jnp.mod(q2_branches + np.pi, two_pi) - np.pi
    cand1 = base1[:, None, None] + wrap[None, :, None] + 0 * wrap[None, None, :]
    cand2 = base2[:, None, None] + 0 * wrap[None, :, None] + wrap[None, None, :]
    ok_branch = jnp.broadcast_to(ahead[:, None, None], cand1.shape)
    cand = jnp.stack([cand1, cand2], axis=-1).reshape(-1, 2)
    ok_branch = ok_branch.reshape(-1)
    violation = jnp.sum(jnp.maximum(lo - cand, 0.0) + jnp.maximum(cand - hi, 0.0), axis=-1)
    inlim = violation <= 0.0
    dist = jnp.sum(jnp.abs(cand - q_prev), axis=-1)
    # Lexicographic preference: reachable branch, inside limits, least violation, nearest.
    big = jnp.asarray(1e6, dt)
    cost = (jnp.where(ok_branch, 0.0, 4 * big) + jnp.where(inlim, 0.0, 2 * big)
            + jnp.where(inlim, 0.0, violation * 100.0) + jnp.minimum(dist, big / 2))
    best = jnp.argmin(cost)
    q = jnp.clip(cand[best], lo, hi)
    any_ok = jnp.any(ok_branch)
    status = jnp.where(inlim[best], Status.OK, Status.CLAMPED)
    status = jnp.where(singular, Status.SINGULAR, status)
    status = jnp.where(inside | ~any_ok, Status.UNREACHABLE, status)
    q = jnp.where(finite, q, jnp.clip(q_prev, lo, hi))
    status = jnp.where(finite, status, Status.INVALID)
    return q, status.astype(jnp.int32)


class AnalyticState(NamedTuple):
    q: jnp.ndarray       #: (2,) rad, the closed-form solution
    status: jnp.ndarray  #: () int32, its :class:`Status` code


@functools.lru_cache(maxsize=None)
def make_analytic() -> Solver:
    """The closed-form solver in the common protocol (one "iteration"): ``init``
    solves, ``step`` is the identity, and ``solve`` returns ``init``'s answer."""

    def default_params():
        return {}

    def init(problem: Problem, key, params) -> AnalyticState:
        return AnalyticState(*analytic_ik(problem.chain, problem.target, problem.q_prev))

    def step(problem: Problem, state, params):
        return state

    def solve(problem: Problem, key, params) -> SolveResult:
        q, status = init(problem, key, params)
        err = pointing_error(problem.chain, q, problem.target)
        err = jnp.where(jnp.isfinite(err), err, jnp.pi)
        return SolveResult(q=q, error=err, iterations=jnp.int32(1), history=err[None],
                           evaluations=jnp.int32(1), status=status,
                           stage_iterations=stage_counts(geometric=1))

    return Solver("analytic", (), 1, default_params, init, step, solve)
