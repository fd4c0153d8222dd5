"""NumPy-only solver runtime: what a deployment imports (the exported solver's artifact,
self-test, solvers and kinematics), and nothing else.  Nothing in this package may
import ``jax``, directly or through ``gimbal_jax.model`` / ``gimbal_jax.solvers``.
The plant twin lives in ``gimbal_jax.twin``, the hardware loop in ``gimbal_jax.hil``.

Exported solver::

    from gimbal_jax.runtime import load_solver
    solver = load_solver("solver.npz")            # verifies, runs the self-test
    q, info = solver.solve(target_xyz_m, q_prev)  # q (n,) rad; info.error, .status, .time_s

A ``q_prev`` that is not one angle per joint raises :class:`SolveInputError` (a
:class:`~gimbal_jax.GimbalJaxError`); any target gives finite angles, a bad one
``Status.INVALID``.
"""
from .artifact import ArtifactError, read_artifact
from .solver import RuntimeSolver, SolveInfo, SolveInputError, load_solver

__all__ = ["ArtifactError", "RuntimeSolver", "SolveInfo", "SolveInputError", "load_solver",
           "read_artifact"]
