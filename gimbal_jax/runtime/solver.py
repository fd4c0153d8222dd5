"""The exported solver, NumPy only: FABRIK, DE and the hybrid FABRIK → DE → LM polish.

A tested twin of ``gimbal_jax.solvers`` (``fabrik``, ``de``, ``hybrid``): the
same algorithms and parameters, compared stage by stage in the test suite, on the
same protocol (``protocol.py``: init / step / finish, one iteration loop): the
artifact's solver name picks a row of :data:`KINDS` (the parameter sections it
reads, the factory that builds it), and :meth:`RuntimeSolver.solve` is sanitise →
``protocol.solve`` → clamp and status, the same for every solver.  Iterations are
counted as in JAX: per stage (FABRIK iterations, DE generations, polish steps, each
until its tolerance), and ``SolveInfo.iterations`` is their total.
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
generations of ``de.pop_size`` members and ``hybrid.polish_steps`` LM steps; with DE's
stall rule on (``de.stall_generations`` k ≥ 1, ``de.stall_tol`` rad; absent: off), DE
also stops after k generations that did not improve its best error by more than
``stall_tol``.
"""
from __future__ import annotations

import math
import os
import time
from typing import Callable, Mapping, NamedTuple

import numpy as np

from .. import GimbalJaxError, limits
from ..status import Status
from .artifact import ArtifactError, read_artifact
from .de import BOUND_RULES, STRATEGIES, Objective, make_de
from .fabrik import make_fabrik, run_fabrik
from .hybrid import make_hybrid
from .kinematics import FastChain
from .protocol import NumpySolver, Problem
from .protocol import solve as solve_problem

__all__ = ["KINDS", "RuntimeSolver", "SolveInfo", "SolveInputError", "SOLVERS", "load_solver"]

FAR_M = 1e15


class SolveInputError(GimbalJaxError, ValueError):
    """A ``solve`` argument of the wrong kind: a warm start ``q_prev`` that is not one
    angle per joint (a caller's bug, refused rather than broadcast or replaced)."""


class SolveInfo(NamedTuple):
    """What one solve reports besides the angles (the fields of JAX's ``SolveResult``).

    error: rad, final pointing error (π for an invalid target); status: a
    :class:`~gimbal_jax.status.Status` code; iterations: the total over the stages,
    ``sum(stage_iterations)`` (JAX's ``SolveResult.iterations``); per stage, each
    until its error first fell to its tolerance (the budget if never):
    fabrik_iterations (FABRIK), generations (DE), polish_steps (the hybrid's LM
    polish: 0 when DE already met the tolerance); evaluations: FK / objective
    evaluations; time_s: wall time of the call.
    """

    error: float
    status: int
    iterations: int
    fabrik_iterations: int
    generations: int
    polish_steps: int
    evaluations: int
    time_s: float

    @property
    def stage_iterations(self) -> tuple:
        """(fabrik_iterations, generations, polish_steps): the slots of
        ``protocol.STAGES`` (JAX's ``SolveResult.stage_iterations``)."""
        return (self.fabrik_iterations, self.generations, self.polish_steps)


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


# ------------------------------------------------------------------ parameter sections
# Each reads one section of the artifact's ``solver`` metadata onto the solver, checked
# against the bounds of limits.py; one ArtifactError line names what is wrong.

def _read_fabrik(s: "RuntimeSolver", fab: Mapping) -> None:
    s.fabrik_tol = _num(fab, "tol", float, "fabrik", *_TOL)
    s.fabrik_iterations = _num(fab, "max_iterations", int, "fabrik", 1,
                               _MAX["max_iterations"])
    s.gain = _per_joint(fab, "joint_gain", s.n_joints, "fabrik", 0.0, 2.0)


def _read_de(s: "RuntimeSolver", de: Mapping) -> None:
    s.strategy = de.get("strategy")
    s.bound_rule = de.get("bound_rule")
    if s.strategy not in STRATEGIES or s.bound_rule not in BOUND_RULES:
        raise ArtifactError(f"artifact parameters: unknown DE strategy "
                            f"{s.strategy!r} or bound rule {s.bound_rule!r}")
    s.pop = _num(de, "pop_size", int, "de", 4, _MAX["pop_size"])
    s.generations = _num(de, "generations", int, "de", 0, _MAX["generations"])
    evals = s.pop * (s.generations + 1)
    if evals > limits.MAX_RUNTIME_EVALUATIONS:
        raise ArtifactError(f"artifact parameters: de.pop_size × (de.generations + 1)"
                            f" = {evals} evaluations per solve, more than the "
                            f"maximum {limits.MAX_RUNTIME_EVALUATIONS}")
    # the stall rule (components/stall.py): absent in artifacts written before it, off
    s.stall_generations = (_num(de, "stall_generations", int, "de", 0, _MAX["generations"])
                           if "stall_generations" in de else 0)
    s.stall_tol = _num(de, "stall_tol", float, "de", *_TOL) if "stall_tol" in de else 0.0
    s.F = _num(de, "F", float, "de", 0.0, 2.0)
    s.CR = _num(de, "CR", float, "de", 0.0, 1.0)
    s.de_tol = _num(de, "tol", float, "de", *_TOL)
    if s.F <= 0.0:
        raise ArtifactError("artifact parameters: de.F must be > 0")


def _read_weights(s: "RuntimeSolver", w: Mapping) -> None:
    for k in ("motion", "smooth", "limit", "roll"):
        if k in w:
            _num(w, k, float, "weights", 0.0)
    if "margin" in w:
        _num(w, "margin", float, "weights", 0.0, math.pi)
    if "inertia" in w:
        _per_joint(w, "inertia", s.n_joints, "weights", 0.0, math.inf)
    try:
        s.objective = Objective(s.fc, w)
    except (TypeError, ValueError) as e:
        raise ArtifactError(f"artifact parameters: bad objective weights ({e})") from None


def _read_hybrid(s: "RuntimeSolver", hyb: Mapping) -> None:
    s.n_spread = _num(hyb, "n_spread", int, "hybrid", 0, s.pop - 2)
    s.spread = _num(hyb, "spread", float, "hybrid", 0.0, math.pi)
    s.polish_steps = _num(hyb, "polish_steps", int, "hybrid", 0, _MAX["polish_steps"])


#: section name → reader, in the order they are read (the hybrid's bounds need de's)
_READERS = {"fabrik": _read_fabrik, "de": _read_de, "weights": _read_weights,
            "hybrid": _read_hybrid}


def _fabrik(s: "RuntimeSolver") -> NumpySolver:
    return make_fabrik(s.fabrik_tol, s.gain, s.fabrik_iterations)


def _de(s: "RuntimeSolver") -> NumpySolver:
    return make_de(s.objective, s.pop, s.generations, s.F, s.CR, s.de_tol, s.strategy,
                   s.bound_rule, s.stall_generations, s.stall_tol)


def _hybrid(s: "RuntimeSolver") -> NumpySolver:
    return make_hybrid(_fabrik(s), s.objective, s.pop, s.generations, s.F, s.CR, s.de_tol,
                       s.strategy, s.bound_rule, s.n_spread, s.spread, s.polish_steps,
                       s.stall_generations, s.stall_tol)


class Kind(NamedTuple):
    """A solver this runtime runs: the parameter sections it reads and its factory."""

    sections: tuple             #: keys of the artifact's ``solver`` metadata it reads
    build: Callable             #: RuntimeSolver (its sections read) -> NumpySolver


#: the artifact's solver name → what runs it (the twins of the JAX registry's entries)
KINDS = {
    "fabrik": Kind(("fabrik",), _fabrik),
    "de": Kind(("de", "weights"), _de),
    "hybrid": Kind(("fabrik", "de", "weights", "hybrid"), _hybrid),
}
SOLVERS = tuple(KINDS)


class RuntimeSolver:
    """An exported solver.  ``solve(target, q_prev=None) -> (q (n,) rad, SolveInfo)``.

    chain: dict of float64 arrays (``origins`` (n, 3) m, ``axes``, ``limits`` (n, 2)
    rad, ``cam_origin``, ``cam_los``, ``cam_up``); params: the artifact's
    ``metadata["solver"]`` (see ``gimbal_jax.deploy.export``).  Not thread-safe
    (one generator and scratch buffers per instance): use one per thread.

    ``solver`` is the :class:`~gimbal_jax.runtime.protocol.NumpySolver` that
    :data:`KINDS` builds for the artifact's solver name; the parameters it read are
    attributes (``fabrik_tol``, ``gain``, ``fabrik_iterations``; ``strategy``,
    ``bound_rule``, ``pop``, ``generations``, ``F``, ``CR``, ``de_tol``,
    ``stall_generations``, ``stall_tol``, ``objective``; ``n_spread``, ``spread``,
    ``polish_steps``).
    """

    def __init__(self, chain: Mapping[str, np.ndarray], params: Mapping, seed: int | None = None):
        self.chain = {k: np.asarray(v, np.float64) for k, v in chain.items()}
        self.params = dict(params)
        self.name = params.get("name")
        kind = KINDS.get(self.name) if isinstance(self.name, str) else None
        if kind is None:
            raise ArtifactError(f"artifact parameters: unknown solver {self.name!r}; this "
                                f"runtime runs {', '.join(SOLVERS)}")
        self.fc = fc = FastChain(self.chain)
        self.n_joints = fc.n
        self.lo = np.array(fc.lo)
        self.hi = np.array(fc.hi)
        self.polish_steps = 0
        for key in _READERS:
            if key in kind.sections:
                _READERS[key](self, _section(params, key))
        self.has_fabrik = "fabrik" in kind.sections
        self.has_de = "de" in kind.sections
        self.solver = kind.build(self)
        self.tol = self.solver.tolerance
        self.deterministic = self.solver.deterministic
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
        become 0; q_prev is clamped into the limits; None means zeros.  A q_prev that
        is not one number per joint is a caller's bug: :class:`SolveInputError`.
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
        qp = [0.0] * n if q_prev is None else self._warm_start(q_prev)
        qp = [min(max(v if math.isfinite(v) else 0.0, self.fc.lo[i]), self.fc.hi[i])
              for i, v in enumerate(qp)]
        return tuple(t), qp, finite

    def _warm_start(self, q_prev) -> list:
        """q_prev as n floats: a sequence of one number per joint (a scalar for a
        one-joint chain), else one :class:`SolveInputError` naming both lengths."""
        n = self.n_joints
        want = f"q_prev: expected {n} joint angle{'s' * (n != 1)} (rad, one per joint)"
        try:
            a = np.asarray(q_prev, np.float64)
        except (TypeError, ValueError):
            raise SolveInputError(f"{want}, found {type(q_prev).__name__} "
                                  f"{_short(q_prev)} (not numbers)") from None
        if a.ndim > 1 or a.size != n:
            found = (f"an array of shape {a.shape}" if a.ndim > 1 else
                     f"{a.size} value{'s' * (a.size != 1)}")
            raise SolveInputError(f"{want}, found {found}")
        return a.reshape(-1).tolist()

    # ------------------------------------------------------------------ stages
    def fabrik_stage(self, target, q_prev):
        """FABRIK from q_prev: (q list, error rad, iterations); inputs already sanitised
        (the self-test's FABRIK check; solvers with a ``fabrik`` section)."""
        return run_fabrik(self.fc, target, q_prev, self.fabrik_tol, self.gain,
                          self.fabrik_iterations)

    # ------------------------------------------------------------------ solve
    def solve(self, target, q_prev=None):
        """Joint angles (n,) rad and :class:`SolveInfo` for target (3,) m, base frame.

        Always finite and inside the limits, whatever the input (NaN, inf, huge,
        unreachable): failures are reported in ``info.status``.
        """
        t0 = time.perf_counter()
        target, qp, finite = self.sanitize(target, q_prev)
        res = solve_problem(self.solver, Problem(self.fc, target, qp, self.rng))
        q, err = res.q, res.error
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
        f_it, gen, p_it = res.stages
        info = SolveInfo(float(err), int(status), f_it + gen + p_it, f_it, gen, p_it,
                         int(res.evaluations), time.perf_counter() - t0)
        return np.array(q, dtype=np.float64), info


def _short(x, limit: int = 40) -> str:
    r = repr(x)
    return r if len(r) <= limit else r[:limit - 1] + "…"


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
