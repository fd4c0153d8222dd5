"""The exported solver, NumPy only: FABRIK, DE and the hybrid FABRIK → DE → LM polish.

A tested twin of ``gimbal_jax.solvers`` (``fabrik``, ``de``, ``hybrid``): the
same algorithms and parameters, compared stage by stage in the test suite.
What differs, by design:

* random numbers come from the solver's own seeded ``numpy.random.Generator``
  (PCG64), not the JAX counter hash — a run (a sequence of ``solve`` calls
  after :meth:`RuntimeSolver.reset`) is reproducible, but not bit-equal to JAX;
* the hybrid skips the DE stage when the FABRIK seed already meets the DE
  tolerance and the objective is the pointing error alone: the seed is a DE
  member, so DE would stop at generation 0 with a best member at least as good
  (the JAX solver evaluates that population; the runtime returns the seed);
* the LM polish stops early once the error is ≤ 1e-9 rad (``polish.POLISH_FLOOR``);
* targets farther than 1e15 m are moved to 1e15 m along the same ray from the
  first joint (the pointing direction changes by < 1e-16 rad), so no square
  can overflow.

The worst case is bounded: at most ``fabrik.max_iterations`` sweeps, ``de.generations``
generations of ``de.pop_size`` members and ``hybrid.polish_steps`` LM steps.
"""
from __future__ import annotations

import math
import os
import time
from typing import Mapping, NamedTuple

import numpy as np

from .. import limits
from ..status import Status
from .artifact import ArtifactError, read_artifact
from .de import BOUND_RULES, STRATEGIES, Objective, run_de
from .fabrik import run_fabrik
from .kinematics import FastChain
from .polish import POLISH_FLOOR, lm_polish

__all__ = ["RuntimeSolver", "SolveInfo", "SOLVERS", "load_solver"]

SOLVERS = ("fabrik", "de", "hybrid")
FAR_M = 1e15


class SolveInfo(NamedTuple):
    """What one solve reports besides the angles.

    error: rad, final pointing error (π for an invalid target); status: a
    :class:`~gimbal_jax.status.Status` code; iterations: DE generations (hybrid,
    de) or FABRIK iterations (fabrik) until the tolerance was met (the budget if
    never); fabrik_iterations, generations, polish_steps: per stage;
    evaluations: FK / objective evaluations; time_s: wall time of the call.
    """

    error: float
    status: int
    iterations: int
    fabrik_iterations: int
    generations: int
    polish_steps: int
    evaluations: int
    time_s: float


def _num(d: Mapping, key: str, kind=float, where="solver", lo=None, hi=None):
    """``d[key]`` as a finite float (or int), within ``[lo, hi]`` where given; else a
    one-line :class:`ArtifactError` naming the parameter and its bounds."""
    try:
        v = d[key]
    except (KeyError, TypeError, IndexError):
        raise ArtifactError(f"artifact parameters: missing {where}.{key}") from None
    if kind is int:
        if isinstance(v, bool) or not isinstance(v, int):
            raise ArtifactError(f"artifact parameters: {where}.{key} must be an integer")
        v = int(v)
    elif isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise ArtifactError(f"artifact parameters: {where}.{key} must be a finite number")
    else:
        v = float(v)
    if (lo is not None and v < lo) or (hi is not None and v > hi):
        raise ArtifactError(f"artifact parameters: {where}.{key} = {v}, expected "
                            f"{lo if lo is not None else '-inf'} … "
                            f"{hi if hi is not None else 'inf'}")
    return v


def _section(params: Mapping, key: str) -> dict:
    v = params.get(key)
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise ArtifactError(f"artifact parameters: {key} must be a mapping")
    return v


def _per_joint(d: Mapping, key: str, n: int, where: str, lo: float, hi: float) -> list:
    """1 or n finite numbers in (lo, hi] (``fabrik.joint_gain``, ``weights.inertia``)."""
    v = d.get(key, 1.0)
    vals = v if isinstance(v, list) else [v]
    ok = len(vals) in (1, n) and all(
        not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x)
        and lo < x <= hi for x in vals)
    if not ok:
        raise ArtifactError(f"artifact parameters: {where}.{key} must be 1 or {n} numbers "
                            f"in ({lo}, {hi}]")
    return [float(x) for x in np.broadcast_to(np.asarray(vals, np.float64), (n,))]


_MAX = limits.SOLVER_STATIC_MAX
#: tolerances (rad), as in the solver: section (config/solver.py)
_TOL = (0.0, 0.1)


class RuntimeSolver:
    """An exported solver.  ``solve(target, q_prev=None) -> (q (n,) rad, SolveInfo)``.

    chain: dict of float64 arrays (``origins`` (n, 3) m, ``axes``, ``limits`` (n, 2)
    rad, ``cam_origin``, ``cam_los``, ``cam_up``); params: the artifact's
    ``metadata["solver"]`` (see ``gimbal_jax.deploy.export``).  Not thread-safe
    (one generator and scratch buffers per instance): use one per thread.
    """

    def __init__(self, chain: Mapping[str, np.ndarray], params: Mapping, seed: int | None = None):
        self.chain = {k: np.asarray(v, np.float64) for k, v in chain.items()}
        self.params = dict(params)
        self.name = params.get("name")
        if self.name not in SOLVERS:
            raise ArtifactError(f"artifact parameters: unknown solver {self.name!r}; this "
                                f"runtime runs {', '.join(SOLVERS)}")
        self.fc = fc = FastChain(self.chain)
        n = fc.n
        self.n_joints = n
        self.lo = np.array(fc.lo)
        self.hi = np.array(fc.hi)
        fab, de, hyb, w = (_section(params, k) for k in ("fabrik", "de", "hybrid", "weights"))
        self.has_fabrik = self.name in ("fabrik", "hybrid")
        self.has_de = self.name in ("de", "hybrid")
        if self.has_fabrik:
            self.fabrik_tol = _num(fab, "tol", float, "fabrik", *_TOL)
            self.fabrik_iterations = _num(fab, "max_iterations", int, "fabrik", 1,
                                          _MAX["max_iterations"])
            self.gain = _per_joint(fab, "joint_gain", n, "fabrik", 0.0, 2.0)
        if self.has_de:
            self.strategy = de.get("strategy")
            self.bound_rule = de.get("bound_rule")
            if self.strategy not in STRATEGIES or self.bound_rule not in BOUND_RULES:
                raise ArtifactError(f"artifact parameters: unknown DE strategy "
                                    f"{self.strategy!r} or bound rule {self.bound_rule!r}")
            self.pop = _num(de, "pop_size", int, "de", 4, _MAX["pop_size"])
            self.generations = _num(de, "generations", int, "de", 0, _MAX["generations"])
            evals = self.pop * (self.generations + 1)
            if evals > limits.MAX_RUNTIME_EVALUATIONS:
                raise ArtifactError(f"artifact parameters: de.pop_size × (de.generations + 1)"
                                    f" = {evals} evaluations per solve, more than the "
                                    f"maximum {limits.MAX_RUNTIME_EVALUATIONS}")
            self.F = _num(de, "F", float, "de", 0.0, 2.0)
            self.CR = _num(de, "CR", float, "de", 0.0, 1.0)
            self.de_tol = _num(de, "tol", float, "de", *_TOL)
            if self.F <= 0.0:
                raise ArtifactError("artifact parameters: de.F must be > 0")
            for k in ("motion", "smooth", "limit", "roll"):
                if k in w:
                    _num(w, k, float, "weights", 0.0)
            if "margin" in w:
                _num(w, "margin", float, "weights", 0.0, math.pi)
            if "inertia" in w:
                _per_joint(w, "inertia", n, "weights", 0.0, math.inf)
            try:
                self.objective = Objective(fc, w)
            except (TypeError, ValueError) as e:
                raise ArtifactError(f"artifact parameters: bad objective weights ({e})") from None
        self.polish_steps = 0
        if self.name == "hybrid":
            self.n_spread = _num(hyb, "n_spread", int, "hybrid", 0, self.pop - 2)
            self.spread = _num(hyb, "spread", float, "hybrid", 0.0, math.pi)
            self.polish_steps = _num(hyb, "polish_steps", int, "hybrid", 0,
                                     _MAX["polish_steps"])
        self.tol = self.de_tol if self.has_de else self.fabrik_tol
        self.seed = (_num(params, "seed", int, "solver", 0, 2 ** 63 - 1) if "seed" in params
                     else 0) if seed is None else int(seed)
        self.reset()
        o = self.chain["origins"][0]
        self._base = (float(o[0]), float(o[1]), float(o[2]))
        self._ahead = (self._base[0] + 1.0, self._base[1], self._base[2])

    def reset(self, seed: int | None = None) -> None:
        """Re-seed the generator (``seed`` or the artifact's): the next solves repeat."""
        if seed is not None:
            self.seed = int(seed)
        self.rng = np.random.default_rng(self.seed)

    # ------------------------------------------------------------------ inputs
    def sanitize(self, target, q_prev):
        """(target 3-tuple, q_prev list, finite): twin of ``solvers.common.sanitize``.

        A target that is not three finite numbers becomes a point 1 m ahead of the
        first joint (its result is then marked INVALID); non-finite q_prev entries
        become 0; q_prev is clamped into the limits; None means zeros.
        """
        n = self.n_joints
        try:
            t = np.asarray(target, np.float64).reshape(-1).tolist()
        except (TypeError, ValueError):
            t = []
        finite = len(t) == 3 and all(map(math.isfinite, t))
        if not finite:
            t = list(self._ahead)
        else:
            o = self._base
            dx, dy, dz = t[0] - o[0], t[1] - o[1], t[2] - o[2]
            r = math.hypot(dx, dy, dz)
            if r > FAR_M:  # keep squares finite (module docstring)
                s = FAR_M / r
                t = [o[0] + s * dx, o[1] + s * dy, o[2] + s * dz]
        if q_prev is None:
            qp = [0.0] * n
        else:
            try:
                qp = np.asarray(q_prev, np.float64).reshape(-1).tolist()
            except (TypeError, ValueError):
                qp = []
            if len(qp) != n:
                qp = [0.0] * n
        qp = [min(max(v if math.isfinite(v) else 0.0, self.fc.lo[i]), self.fc.hi[i])
              for i, v in enumerate(qp)]
        return tuple(t), qp, finite

    # ------------------------------------------------------------------ stages
    def fabrik_stage(self, target, q_prev):
        """FABRIK from q_prev: (q list, error rad, iterations); inputs already sanitised."""
        return run_fabrik(self.fc, target, q_prev, self.fabrik_tol, self.gain,
                          self.fabrik_iterations)

    def _population(self, q_prev, q_seed=None) -> np.ndarray:
        """Initial population (n, P): uniform inside the limits; member 0 q_prev (DE) or,
        for the hybrid (Alg. 1 l.2–3), member 0 the FABRIK seed, member 1 q_prev and
        ``n_spread`` members N(seed, spread²) clamped into the limits."""
        n, pop = self.n_joints, self.pop
        lo, hi = self.fc.lo_col, self.fc.hi_col
        x = lo + self.rng.random((n, pop)) * (hi - lo)
        if q_seed is None:
            x[:, 0] = q_prev
            return x
        seed = np.asarray(q_seed).reshape(n, 1)
        ns = self.n_spread
        if ns:
            z = self.rng.standard_normal((n, ns))
            x[:, 2:2 + ns] = np.clip(seed + self.spread * z, lo, hi)
        x[:, 1] = q_prev
        x[:, 0] = q_seed
        return x

    def _de_stage(self, target, q_prev, x):
        self.objective.set_target(target, q_prev)
        x, f, e, gen = run_de(self.objective, x, self.F, self.CR, self.de_tol,
                              self.generations, self.strategy, self.bound_rule, self.rng)
        b = int(np.argmin(f))
        return [float(v) for v in x[:, b]], float(e[b]), gen

    # ------------------------------------------------------------------ solve
    def solve(self, target, q_prev=None):
        """Joint angles (n,) rad and :class:`SolveInfo` for target (3,) m, base frame.

        Always finite and inside the limits, whatever the input (NaN, inf, huge,
        unreachable): failures are reported in ``info.status``.
        """
        t0 = time.perf_counter()
        n = self.n_joints
        target, qp, finite = self.sanitize(target, q_prev)
        f_it = gen = 0
        evals = 0
        if self.name == "fabrik":
            q, err, f_it = self.fabrik_stage(target, qp)
            evals = f_it * (n + 1)
            iterations = f_it
        elif self.name == "de":
            q, err, gen = self._de_stage(target, qp, self._population(qp))
            evals = self.pop * (gen + 1)
            iterations = gen
        else:
            q, err, f_it = self.fabrik_stage(target, qp)
            evals = f_it * (n + 1)
            err_q = err                     # fc.error(q, target), exactly (FABRIK's own)
            if not (self.objective.pure and err <= self.de_tol):
                q, err, gen = self._de_stage(target, qp, self._population(qp, q))
                evals += self.pop * (gen + 1)
                err_q = None
            iterations = gen
            if self.polish_steps:
                q_p, err_p = lm_polish(self.fc, target, q, self.polish_steps,
                                       floor=POLISH_FLOOR, err=err_q)
                if err_p < err:
                    q, err = q_p, err_p
                evals += self.polish_steps * (n + 1)
        # finish: twin of solvers.common.finish (clamp, status, invalid lanes)
        lo, hi = self.fc.lo, self.fc.hi
        ok_q = all(map(math.isfinite, q)) and math.isfinite(err)
        if finite and ok_q:
            q = [min(max(v, lo[i]), hi[i]) for i, v in enumerate(q)]
            if err <= self.tol:
                status = Status.OK
            elif any(v <= lo[i] + 1e-6 or v >= hi[i] - 1e-6 for i, v in enumerate(q)):
                status = Status.CLAMPED
            else:
                status = Status.NOT_CONVERGED
        else:
            q, err, status = qp, math.pi, Status.INVALID
        info = SolveInfo(float(err), int(status), int(iterations), int(f_it), int(gen),
                         int(self.polish_steps), int(evals), time.perf_counter() - t0)
        return np.array(q, dtype=np.float64), info


def load_solver(path: str | os.PathLike, expected_chain: Mapping | None = None, *,
                self_test: bool = True, seed: int | None = None) -> RuntimeSolver:
    """Load an exported solver: verify the file (format version, checksum, [geometry
    against ``expected_chain``]), run its self-test vectors and refuse any mismatch
    with one :class:`~gimbal_jax.runtime.artifact.ArtifactError`."""
    from .selftest import run_selftest

    art = read_artifact(path, expected_chain)
    params = art.metadata.get("solver")
    if not isinstance(params, dict):
        raise ArtifactError(f"{art.path}: no solver parameters in the metadata")
    try:
        solver = RuntimeSolver(art.chain, params, seed=seed)
    except ArtifactError as e:
        raise ArtifactError(f"{art.path}: {e}") from None
    if self_test:
        for key in ("selftest_targets", "selftest_fk_q", "selftest_lm_q0"):
            a = art.arrays.get(key)
            if a is not None and a.ndim >= 1 and a.shape[0] > limits.MAX_SELFTEST_VECTORS:
                raise ArtifactError(f"{art.path}: {a.shape[0]} self-test vectors in {key}, "
                                    f"more than the maximum {limits.MAX_SELFTEST_VECTORS}")
        try:
            failures = run_selftest(solver, art.arrays)
        except Exception as e:  # noqa: BLE001 — vectors of any shape or dtype from the file
            failures = [f"malformed self-test vectors ({type(e).__name__}: {e})"]
        if failures:
            more = f" (and {len(failures) - 1} more)" if len(failures) > 1 else ""
            raise ArtifactError(f"{art.path}: self-test failed: {failures[0]}{more}")
        solver.reset()
    solver.metadata = art.metadata
    return solver
