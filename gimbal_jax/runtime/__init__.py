"""NumPy-only solver runtime: what a deployment imports (the exported solver's artifact,
self-test, solvers and kinematics), and nothing else.  Nothing in this package may
import ``jax``, directly or through ``gimbal_jax.model`` / ``gimbal_jax.solvers``.
The plant twin lives in ``gimbal_jax.twin``, the hardware loop in ``gimbal_jax.hil``.

Exported solver::

    from gimbal_jax.runtime import load_solver
    solver = load_solver("solver.npz")            # verifies, runs the self-test
    q, info = solver.solve(target_xyz_m, q_prev)  # q (n,) rad; info.error, .status, .time_s
"""
from .artifact import ArtifactError, read_artifact
from .solver import RuntimeSolver, SolveInfo, load_solver

__all__ = ["ArtifactError", "RuntimeSolver", "SolveInfo", "load_solver", "read_artifact"]
