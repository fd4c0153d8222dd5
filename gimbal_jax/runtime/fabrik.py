"""NumPy twin of :mod:`gimbal_jax.solvers.fabrik` (FABRIK for revolute joints, scalar math).

Same algorithm, step for step (Aristidou & Lasenby 2011; paper §2.2.1,
Algorithm 1 l.4–12): points J_1…J_n, camera C and LOS link end E = C + d·LOS
with d = |T − C|; forward reaching from E' = T towards the base,
P'_k = P'_{k+1} + L_k (P_k − P'_{k+1}) / |P_k − P'_{k+1}|; backward pass with
hinge constraints: each joint turns its downstream body by the least-squares
hinge angle atan2(Σ a·(v⊥ × w⊥), Σ v⊥·w⊥), scaled by its gain, then clamped
to its limits.  Iterates while the pointing error > tol, at most
``max_iterations`` times.  Points are 3-tuples of floats; q a list of floats (rad).

On the solver protocol (``protocol.py``): :func:`make_fabrik` is init (the error of
q_prev) and step (one sweep), like ``solvers.fabrik.make_fabrik``.
"""
from __future__ import annotations

import math
from typing import NamedTuple

from .kinematics import FastChain, norm3
from .protocol import NumpySolver, Problem, Result, Run, iterate, stage_counts

__all__ = ["FabrikState", "fabrik_sweep", "hinge_angle", "make_fabrik", "run_fabrik"]


def hinge_angle(axis, pivot, points, goals) -> float:
    """Angle (rad) about ``axis`` through ``pivot`` best moving points onto goals (hinge
    constraint: both pivot-relative vectors projected on the plane ⊥ axis)."""
    ax, ay, az = axis
    s = 0.0
    c = 0.0
    for p, g in zip(points, goals):
        vx, vy, vz = p[0] - pivot[0], p[1] - pivot[1], p[2] - pivot[2]
        wx, wy, wz = g[0] - pivot[0], g[1] - pivot[1], g[2] - pivot[2]
        k = vx * ax + vy * ay + vz * az
        vx, vy, vz = vx - k * ax, vy - k * ay, vz - k * az
        k = wx * ax + wy * ay + wz * az
        wx, wy, wz = wx - k * ax, wy - k * ay, wz - k * az
        s += (vy * wz - vz * wy) * ax + (vz * wx - vx * wz) * ay + (vx * wy - vy * wx) * az
        c += vx * wx + vy * wy + vz * wz
    return math.atan2(s, c)


def _points(fc: FastChain, q, d: float):
    """(world joint axes, points [J_1…J_n, C, E]) for q and LOS link length d (m)."""
    pos, axes, cam, los = fc.joint_frames(q)
    end = (cam[0] + d * los[0], cam[1] + d * los[1], cam[2] + d * los[2])
    return axes, pos + [cam, end]


def fabrik_sweep(fc: FastChain, q, target, gain) -> list:
    """One forward + backward reaching iteration; q (n floats, rad) → list of n floats."""
    n = fc.n
    q = [float(v) for v in q]
    pos, axes, cam, los = fc.joint_frames(q)
    d = norm3((target[0] - cam[0], target[1] - cam[1], target[2] - cam[2]))
    pts = pos + [cam, (cam[0] + d * los[0], cam[1] + d * los[1], cam[2] + d * los[2])]
    lengths = [norm3((pts[k + 1][0] - pts[k][0], pts[k + 1][1] - pts[k][1],
                      pts[k + 1][2] - pts[k][2])) for k in range(n + 1)]
    # 1. forward reaching, end → base (Alg. 1 l.6–7)
    reached = [None] * (n + 2)
    reached[n + 1] = tuple(target)
    for k in range(n, -1, -1):
        nx = reached[k + 1]
        u = (pts[k][0] - nx[0], pts[k][1] - nx[1], pts[k][2] - nx[2])
        scale = lengths[k] / max(norm3(u), 1e-30)
        reached[k] = (nx[0] + scale * u[0], nx[1] + scale * u[1], nx[2] + scale * u[2])
    # 2. backward reaching with hinge projection, base → end (Alg. 1 l.9–11); the
    # world axis of joint i is R_1…R_{i−1} a_i (= R_i a_i)
    for i in range(n):
        if i:
            axes, pts = _points(fc, q, d)
        delta = hinge_angle(axes[i], pts[i], pts[i + 1:], reached[i + 1:])
        q[i] = min(max(q[i] + gain[i] * delta, fc.lo[i]), fc.hi[i])
    return q


class FabrikState(NamedTuple):
    q: list         #: n floats, rad
    error: float    #: rad, pointing error of q


def make_fabrik(tol: float, gain, max_iterations: int) -> NumpySolver:
    """FABRIK on the protocol: tol rad; gain n floats (hinge-angle gain per joint);
    at most ``max_iterations`` sweeps.  ``stages`` = (iterations, 0, 0), evaluations
    (n + 1) per iteration, as the JAX solver counts them."""

    def init(problem: Problem) -> FabrikState:
        q = [float(v) for v in problem.q_prev]
        return FabrikState(q, problem.fc.error(q, problem.target))

    def step(problem: Problem, state: FabrikState) -> FabrikState:
        q = fabrik_sweep(problem.fc, state.q, problem.target, gain)
        return FabrikState(q, problem.fc.error(q, problem.target))

    def finish(problem: Problem, run: Run) -> Result:
        return Result(run.state.q, run.error, stage_counts(geometric=run.iterations),
                      run.iterations * (problem.fc.n + 1))

    return NumpySolver("fabrik", max_iterations, tol, init, step, _error, finish,
                       deterministic=True)


def _error(state: FabrikState) -> float:
    return state.error


def run_fabrik(fc: FastChain, target, q0, tol: float, gain, max_iterations: int):
    """Iterate to tolerance: returns (q list, error rad, iterations run)."""
    solver = make_fabrik(tol, gain, max_iterations)
    problem = Problem(fc, target, q0, None)
    run = iterate(solver.step, solver.error, problem, solver.init(problem), tol,
                  max_iterations)
    return run.state.q, run.error, run.iterations
