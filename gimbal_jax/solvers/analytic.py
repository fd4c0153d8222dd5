"""Exact closed-form IK for two-axis gimbals, parallax offsets included, in the solver
protocol.  The derivation and the closed form itself live in
``gimbal_jax/components/analytic_ik.py`` (one copy for JAX and the NumPy twin); this
module checks that a chain admits it and wraps it as a solver.
"""
from __future__ import annotations

import functools
from typing import NamedTuple

import jax.numpy as jnp
import numpy as np

from .. import GimbalJaxError
from ..model.chain import Chain
from ..components.analytic_ik import closed_form_ik
from ..model.geometry import pointing_error
from .base import Problem, Solver, SolveResult, stage_counts


class UnsupportedGeometry(GimbalJaxError, ValueError):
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
    """Closed-form IK for one target (components/analytic_ik.py, the one copy).

    chain:  two-joint :class:`Chain` satisfying :func:`check_supported`
    target: (3,) m, base frame;  q_prev: (2,) rad
    Returns ``(q (2,) rad, status () int32)``; q is finite and inside the limits.
    """
    return closed_form_ik(chain.origins, chain.axes, chain.limits, chain.cam_origin,
                          chain.cam_los, target, q_prev, jnp)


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
