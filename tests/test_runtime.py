"""The NumPy runtime: import without JAX, artifact verification, twin of the JAX solvers."""
from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import N_SMALL, REPO, assert_one_line_error, make_gimbal
from gimbal_jax.config import parse
from gimbal_jax.config.solver import SolverParams
from gimbal_jax.deploy.export import resolved_params
from gimbal_jax.model import chain_from_config
from gimbal_jax.runtime import ArtifactError, RuntimeSolver, load_solver, read_artifact
from gimbal_jax.runtime.artifact import FORMAT_VERSION, checksum, write_artifact
from gimbal_jax.runtime.kinematics import FastChain, chain_arrays_from_config, forward, \
    los_jacobian, los_residual
from gimbal_jax.status import Status

N_TWIN = 64  # reference targets for the twin comparisons


def _solve_blocks(name, chain, targets, q_prev=None):
    """``solve_batch(get_solver(name), chain, targets, q_prev)`` (seed 0), solved in
    blocks of N_SMALL targets: the batch shape test_solvers.py compiles, so no
    second compile per solver for 64 targets.  Each block gets the keys that
    solve_batch gives those targets in the whole batch: the same per-target result."""
    from gimbal_jax.solvers import get_solver, solve_batch

    n = len(targets)
    assert n % N_SMALL == 0
    root = jax.random.key(0)
    keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(n))
    if q_prev is None:
        q_prev = np.zeros((n, chain.n_joints))
    parts = [solve_batch(get_solver(name), chain, targets[k:k + N_SMALL],
                         q_prev[k:k + N_SMALL], keys=keys[k:k + N_SMALL])
             for k in range(0, n, N_SMALL)]
    return jax.tree.map(lambda *xs: np.concatenate([np.asarray(x) for x in xs]), *parts)


def _rt(gimbal, name="hybrid", **sections) -> RuntimeSolver:
    sp = parse(SolverParams, {"name": name, **sections})
    chain = chain_arrays_from_config(gimbal)
    return RuntimeSolver(chain, resolved_params(sp, chain["origins"].shape[0]))


# ------------------------------------------------------------------ import without JAX

BLOCKER = """
import sys
class _NoJax:
    def find_spec(self, name, path=None, target=None):
        if name == "jax" or name.startswith(("jax.", "jaxlib")):
            raise ImportError("jax is blocked in this test")
sys.meta_path.insert(0, _NoJax())
for m in [m for m in sys.modules if m == "jax" or m.startswith(("jax.", "jaxlib"))]:
    del sys.modules[m]
"""


def test_runtime_imports_and_solves_with_jax_unimportable(artifact):
    code = BLOCKER + textwrap.dedent(f"""
        import numpy as np
        from gimbal_jax.runtime import load_solver
        s = load_solver({str(artifact)!r})
        q, info = s.solve([3.0, 1.0, 0.5], None)
        assert np.all(np.isfinite(q)) and info.status == 0, info
        assert not [m for m in sys.modules if m == "jax" or m.startswith("jax.")]
        print("ok", info.error)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         cwd=REPO, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")


# ------------------------------------------------------------------ kinematics fast paths

@pytest.mark.parametrize("n", [2, 3])
def test_fast_chain_equals_forward(n):
    rng = np.random.default_rng(n)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    los = np.array([1.0, 0.0, 0.0])
    chain = {"origins": rng.normal(size=(n, 3)) * 0.05, "axes": axes,
             "limits": np.tile([-3.0, 3.0], (n, 1)), "cam_origin": np.array([0.02, 0.01, 0.0]),
             "cam_los": los, "cam_up": np.array([0.0, 0.0, 1.0])}
    fc = FastChain(chain)
    x = rng.uniform(-3, 3, size=(n, 20))
    cam, l, up = fc.population_ray(x, with_up=True)
    for j in range(20):
        pose = forward(chain, x[:, j])
        np.testing.assert_allclose(cam[:, j], pose.camera, atol=1e-14)
        np.testing.assert_allclose(l[:, j], pose.los, atol=1e-14)
        np.testing.assert_allclose(up[:, j], pose.rotation @ chain["cam_up"], atol=1e-14)
        c2, l2 = fc.ray(list(x[:, j]))
        np.testing.assert_allclose(c2, pose.camera, atol=1e-14)
        np.testing.assert_allclose(l2, pose.los, atol=1e-14)
    t = np.array([1.0, -2.0, 0.5])
    e = fc.population_error(x, t)
    e_ref = [fc.error(list(x[:, j]), t) for j in range(20)]
    np.testing.assert_allclose(e, e_ref, atol=1e-14)


@pytest.mark.parametrize("n", [2, 3])
def test_closed_form_scalar_kinematics_equals_frames(n):
    """The generated closed forms (ray, error, joint frames, ray Jacobian) against the
    generic rotation-matrix frames and the analytic LOS Jacobian."""
    from gimbal_jax.runtime.kinematics import angle3

    rng = np.random.default_rng(10 + n)
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    chain = {"origins": rng.normal(size=(n, 3)) * 0.05, "axes": axes,
             "limits": np.tile([-3.0, 3.0], (n, 1)), "cam_origin": np.array([0.02, 0.01, 0.0]),
             "cam_los": np.array([1.0, 0.0, 0.0]), "cam_up": np.array([0.0, 0.0, 1.0])}
    fc = FastChain(chain)
    t = (1.0, -2.0, 0.5)
    for _ in range(20):
        q = list(rng.uniform(-3, 3, n))
        pos, rots, cam, los = fc.frames(q)
        c2, l2 = fc.ray(q)
        np.testing.assert_allclose(c2, cam, atol=1e-14)
        np.testing.assert_allclose(l2, los, atol=1e-14)
        d = (t[0] - cam[0], t[1] - cam[1], t[2] - cam[2])
        assert abs(fc.error(q, t) - angle3(los, d)) <= 1e-14
        p3, w3, c3, l3 = fc.joint_frames(q)
        for j in range(n):
            np.testing.assert_allclose(p3[j], pos[j], atol=1e-14)
            np.testing.assert_allclose(w3[j], np.reshape(rots[j], (3, 3)) @ axes[j], atol=1e-14)
        cj, lj, dc, dl = fc.ray_jacobian(q)
        pose = forward(chain, np.array(q))
        for j in range(n):
            w = pose.joint_rotations[j] @ axes[j]
            np.testing.assert_allclose(dl[j], np.cross(w, pose.los), atol=1e-13)
            np.testing.assert_allclose(dc[j], np.cross(w, pose.camera - pose.joint_positions[j]),
                                       atol=1e-13)


@pytest.mark.parametrize("strategy,bound_rule", [
    ("best1bin", "reinit"), ("rand1bin", "reflect"), ("current_to_best1bin", "clip"),
    ("best1bin", "midpoint")])
def test_run_de_equals_one_draw_per_generation(example_gimbal, strategy, bound_rule):
    """run_de draws the budget's uniforms in one block and hands back the unused ones:
    the same numbers, and the same stream afterwards, as de_generation once a generation
    with rng.random((4 + 2n, P))."""
    from gimbal_jax.runtime.de import de_generation, run_de

    for weights in ({}, {"motion": 0.1, "smooth": 0.2}):
        rt = _rt(example_gimbal, "de", de={"strategy": strategy, "bound_rule": bound_rule},
                 weights=weights)
        obj = rt.objective
        for k, (target, tol) in enumerate([((2.0, -1.0, 0.4), 1e-4), ((0.5, 3.0, -0.2), 0.0),
                                           ((3.0, 0.2, 1.0), 1e-2)]):
            obj.set_target(target, (0.1, 0.0))
            x0 = rt.lo[:, None] + np.random.default_rng(k).random((2, 50)) * \
                (rt.hi - rt.lo)[:, None]
            a, b = np.random.default_rng(k + 7), np.random.default_rng(k + 7)
            x1, f1, e1, g1 = run_de(obj, x0.copy(), 0.8, 0.9, tol, 12, strategy, bound_rule, a)
            x, (f, e), g = x0.copy(), obj(x0), 0
            while g < 12 and e[int(np.argmin(f))] > tol:
                x, f, e = de_generation(obj, x, f, e, 0.8, 0.9, strategy, bound_rule,
                                        b.random((8, 50)))
                g += 1
            assert g1 == g
            np.testing.assert_allclose(x1, x, atol=1e-12)
            np.testing.assert_allclose(f1, f, atol=1e-12)
            np.testing.assert_allclose(e1, e, atol=1e-12)
            np.testing.assert_array_equal(a.random(8), b.random(8))
            m = np.random.Generator(np.random.MT19937(k))     # no advance(): per generation
            x2, f2, e2, g2 = run_de(obj, x0.copy(), 0.8, 0.9, tol, 12, strategy, bound_rule, m)
            assert g2 <= 12 and np.all(np.isfinite(f2))


def test_los_jacobian_matches_finite_differences(example_gimbal):
    chain = chain_arrays_from_config(example_gimbal)
    q, t, h = np.array([0.4, -0.3]), np.array([2.0, 1.0, 0.7]), 1e-6
    J = los_jacobian(chain, q, t)
    Jn = np.stack([(los_residual(chain, q + h * e, t) - los_residual(chain, q - h * e, t))
                   / (2 * h) for e in np.eye(2)], axis=1)
    np.testing.assert_allclose(J, Jn, atol=1e-8)


# ------------------------------------------------------------------ twin, stage by stage

def test_fabrik_seed_equals_jax(chain64, example_gimbal, reference):
    targets = reference["targets"][:N_TWIN]
    rng = np.random.default_rng(3)
    q_prev = np.clip(reference["q_ref"][:N_TWIN] + np.radians(rng.normal(0, 3, (N_TWIN, 2))),
                     np.radians([-170, -45]), np.radians([170, 90]))
    q_prev[::2] = 0.0  # half cold, half warm
    jres = _solve_blocks("fabrik", chain64, targets, q_prev)
    rt = _rt(example_gimbal, "fabrik")
    out = [rt.solve(t, qp) for t, qp in zip(targets, q_prev)]
    q_rt = np.array([q for q, _ in out])
    assert np.max(np.abs(q_rt - np.asarray(jres.q))) <= 1e-6
    # iterations and the stage counts mean what they mean in JAX: FABRIK is
    # deterministic, so they are equal, target by target
    np.testing.assert_array_equal([i.iterations for _, i in out], np.asarray(jres.iterations))
    np.testing.assert_array_equal([i.stage_iterations for _, i in out],
                                  np.asarray(jres.stage_iterations))


@pytest.mark.parametrize("strategy,bound_rule", [
    ("best1bin", "reinit"), ("rand1bin", "reinit"), ("current_to_best1bin", "reinit"),
    ("best1bin", "reflect"), ("best1bin", "midpoint"), ("best1bin", "clip")])
def test_de_generation_equals_jax(chain64, example_gimbal, strategy, bound_rule):
    from gimbal_jax.solvers import Problem
    from gimbal_jax.solvers.de import de_generation, de_params, evaluate_population
    from gimbal_jax.solvers.rng import uniform
    from gimbal_jax.runtime.de import de_generation as np_generation

    rt = _rt(example_gimbal, "de", de={"strategy": strategy, "bound_rule": bound_rule},
             weights={"motion": 0.1, "smooth": 0.2, "limit": 0.3})
    rng = np.random.default_rng(5)
    lim = np.radians([[-170, 170], [-45, 90]])
    x0 = rng.uniform(lim[:, :1], lim[:, 1:], size=(2, 50))
    target, q_prev = np.array([2.0, -1.0, 0.4]), np.array([0.3, 0.1])
    w = rt.objective
    params = de_params()._replace(weights=de_params().weights._replace(
        motion=jnp.asarray(0.1), smooth=jnp.asarray(0.2), limit=jnp.asarray(0.3)))
    prob = Problem(chain64, jnp.asarray(target), jnp.asarray(q_prev))
    # jitted, as the solver runs them (op by op they cost ~100 XLA compiles, ~10 s)
    state = jax.jit(evaluate_population)(prob, jnp.asarray(x0), params, jnp.uint32(99))
    w.set_target(target, q_prev)
    f, e = w(x0)
    np.testing.assert_allclose(f, np.asarray(state.f), atol=1e-12)
    generation = jax.jit(de_generation, static_argnums=(3, 4))
    draws = jax.jit(lambda seed, gen: uniform(seed, gen, (8, 50), jnp.float64))
    for gen in range(3):
        u = np.asarray(draws(state.seed, state.gen))
        state = generation(prob, state, params, strategy, bound_rule)
        x0, f, e = np_generation(w, x0, f, e, 0.8, 0.9, strategy, bound_rule, u)
        np.testing.assert_allclose(x0, np.asarray(state.x), atol=1e-12)
        np.testing.assert_allclose(f, np.asarray(state.f), atol=1e-12)
        np.testing.assert_allclose(e, np.asarray(state.e), atol=1e-12)


def test_three_axis_objective_with_roll_equals_jax():
    from gimbal_jax.config import Gimbal
    from gimbal_jax.runtime.de import Objective
    from gimbal_jax.solvers.objective import default_weights, population_objective

    g = parse(Gimbal, {"joints": [
        {"name": "yaw", "axis": [0, 0, 1]},
        {"name": "roll", "axis": [1, 0, 0], "origin": [0.02, 0, 0.03], "limits_deg": [-30, 30]},
        {"name": "pitch", "axis": [0, 1, 0], "origin": [0, 0.01, 0.02]}],
        "camera": {"origin": [0.02, 0, 0], "los": [1, 0, 0]}})
    chain = chain_from_config(g, dtype=jnp.float64)
    x = np.random.default_rng(1).uniform(-0.5, 0.5, (3, 30))
    t, qp = np.array([3.0, 1.0, -0.5]), np.zeros(3)
    w = default_weights(3)._replace(roll=jnp.asarray(0.7), motion=jnp.asarray(0.05))
    f_j, e_j = population_objective(chain, jnp.asarray(x), jnp.asarray(t), jnp.asarray(qp), w)
    obj = Objective(FastChain(chain_arrays_from_config(g)),
                    {"roll": 0.7, "motion": 0.05, "inertia": [1.0, 1.0, 1.0]})
    obj.set_target(t, qp)
    f_n, e_n = obj(x)
    np.testing.assert_allclose(e_n, np.asarray(e_j), atol=1e-12)
    np.testing.assert_allclose(f_n, np.asarray(f_j), atol=1e-12)


def test_lm_step_equals_jax(chain64, example_gimbal, reference):
    from gimbal_jax.solvers.least_squares import lm_step as jax_step
    from gimbal_jax.runtime.polish import lm_step

    fc = FastChain(chain_arrays_from_config(example_gimbal))
    step = jax.jit(lambda t, q, e, lam: jax_step(chain64, t, q, e, lam))
    for i in range(5):
        t = reference["targets"][i]
        q = reference["q_ref"][i] + np.radians([1.5, -1.0])
        err = fc.error(list(q), t)
        for lam in (1e-3, 1.0, 1e4):
            qj, ej, lj, okj = step(jnp.asarray(t), jnp.asarray(q), jnp.asarray(err),
                                   jnp.asarray(lam))
            qn, en, ln, okn = lm_step(fc, tuple(t), list(q), err, lam)
            np.testing.assert_allclose(qn, np.asarray(qj), atol=1e-12)
            assert abs(en - float(ej)) <= 1e-12 and bool(okj) == okn
            assert ln == pytest.approx(float(lj), rel=1e-12)


def test_final_errors_within_tolerance_both(chain64, example_gimbal, reference):
    targets = reference["targets"][:N_TWIN]
    jres = _solve_blocks("hybrid", chain64, targets)
    rt = _rt(example_gimbal, "hybrid")
    err_rt = np.array([rt.solve(t)[1].error for t in targets])
    assert np.percentile(np.asarray(jres.error), 95) <= 1e-6
    assert np.percentile(err_rt, 95) <= 1e-6 and np.max(err_rt) <= 1e-4
    rt0 = _rt(example_gimbal, "hybrid", hybrid={"polish_steps": 0})
    err0 = np.array([rt0.solve(t)[1].error for t in targets])
    assert np.percentile(err0, 95) <= 1e-4


def test_hybrid_counts_every_stage_as_jax(chain64, example_gimbal, reference):
    """``SolveInfo.iterations`` is the total over the stages, as JAX's
    ``SolveResult.iterations`` (it counted DE generations alone before issue 24):
    the FABRIK seed's count equals JAX's target by target (a deterministic stage);
    DE generations and polish steps stay within their budgets, and the polish counts
    0 steps where DE met the tolerance, as in JAX."""
    from gimbal_jax.runtime.protocol import STAGES
    from gimbal_jax.solvers.base import STAGES as JAX_STAGES

    assert STAGES == JAX_STAGES
    targets = reference["targets"][:N_TWIN]
    jres = _solve_blocks("hybrid", chain64, targets)
    rt = _rt(example_gimbal, "hybrid")
    infos = [rt.solve(t)[1] for t in targets]
    st = np.array([i.stage_iterations for i in infos])
    np.testing.assert_array_equal(st[:, 0], np.asarray(jres.stage_iterations)[:, 0])
    np.testing.assert_array_equal([i.iterations for i in infos], st.sum(axis=1))
    assert np.all(st[:, 1] <= rt.generations) and np.all(st[:, 2] <= rt.polish_steps)
    assert np.all(st.sum(axis=1) > st[:, 1])          # not DE generations alone
    for counts in (st, np.asarray(jres.stage_iterations)):
        met = counts[:, 1] < rt.generations           # DE stopped at its tolerance ...
        assert np.all(counts[met, 2] == 0)            # ... so the polish counts no step
    de = _rt(example_gimbal, "de", de={"generations": 7})
    for t in targets[:8]:
        _, i = de.solve(t)
        assert i.stage_iterations == (0, i.iterations, 0) and i.generations <= 7


def test_runtime_dispatches_through_its_table(example_gimbal):
    """No branch on the solver's name in the runtime: each solver is a row of KINDS
    whose factory builds a NumpySolver of that name (issue 24, item 6)."""
    import ast

    from gimbal_jax.runtime import solver as rs
    from gimbal_jax.runtime.protocol import NumpySolver

    assert rs.SOLVERS == tuple(rs.KINDS) == ("fabrik", "de", "hybrid")
    for name in rs.SOLVERS:
        s = _rt(example_gimbal, name)
        assert isinstance(s.solver, NumpySolver) and s.solver.name == name
        assert s.deterministic == (name == "fabrik")
    names = set(rs.SOLVERS)

    def constants(node):
        items = node.elts if isinstance(node, (ast.Tuple, ast.List, ast.Set)) else [node]
        return {c.value for c in items if isinstance(c, ast.Constant)}

    for f in (REPO / "gimbal_jax" / "runtime").glob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Compare):   # name == "de", name in ("fabrik", "hybrid")
                hit = [c for op, c in zip(node.ops, node.comparators)
                       if isinstance(op, (ast.Eq, ast.NotEq, ast.In, ast.NotIn))
                       and constants(c) & names]
                assert not hit, f"{f.name}:{node.lineno} branches on a solver name"


@pytest.mark.parametrize("rule", ["reinit", "reflect", "midpoint", "clip"])
def test_bound_rules_are_one_law_for_numpy_and_jax(rule):
    """components/bounds.py on NumPy and on jax.numpy (float64): the same bits op by
    op, inside the limits, and the JAX solver's re-export is that function.  Under jit
    XLA may fuse reinit's lo + u (hi − lo) into one multiply-add: within an ulp."""
    from gimbal_jax.components.bounds import apply_bounds
    from gimbal_jax.solvers import bounds as jax_bounds

    assert jax_bounds.apply_bounds is apply_bounds
    rng = np.random.default_rng(4)
    lo, hi = np.radians([[-170.0], [-45.0]]), np.radians([[170.0], [90.0]])
    x = rng.uniform(-12.0, 12.0, (2, 64))
    parent = rng.uniform(lo, hi, (2, 64))
    u = rng.random((2, 64))
    a = apply_bounds(rule, x, parent, lo, hi, u)
    args = tuple(map(jnp.asarray, (x, parent, lo, hi, u)))
    np.testing.assert_array_equal(a, np.asarray(apply_bounds(rule, *args)))
    jitted = jax.jit(lambda *v: apply_bounds(rule, *v))(*args)
    np.testing.assert_allclose(a, np.asarray(jitted), rtol=0, atol=1e-15)
    assert np.all((a >= lo) & (a <= hi))
    inside = (x >= lo) & (x <= hi)
    np.testing.assert_array_equal(a[inside], x[inside])
    with pytest.raises(ValueError, match="expected one of"):
        apply_bounds("wrap", x, parent, lo, hi, u)


def test_runs_are_reproducible_and_bounded(example_gimbal, reference):
    rt = _rt(example_gimbal, "de", de={"generations": 7})
    a = [rt.solve(t) for t in reference["targets"][:5]]
    rt.reset()
    b = [rt.solve(t) for t in reference["targets"][:5]]
    for (qa, ia), (qb, ib) in zip(a, b):
        np.testing.assert_array_equal(qa, qb)
        assert ia.generations == ib.generations <= 7 and ia.evaluations <= 50 * 8


# ------------------------------------------------------------------ fuzzed targets

LATERAL = make_gimbal(o2=(0.03, 0.04, 0.05), cam=(0.02, 0.03, 0.01))  # 7 cm lateral offset
SOLVERS = {name: _rt(g, name, de={"generations": 6})
           for g in (LATERAL,) for name in ("hybrid", "fabrik", "de")}

special = st.sampled_from([math.nan, math.inf, -math.inf, 0.0, 1e12, -1e12, 1e300, 1e-300])
coord = st.one_of(special, st.floats(-50, 50, allow_nan=False))
near_axis = st.tuples(st.floats(-0.06, 0.06), st.floats(-0.06, 0.06), st.floats(-5, 5))


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(target=st.one_of(st.tuples(coord, coord, coord), near_axis),
       q_prev=st.one_of(st.none(), st.tuples(coord, coord)),
       name=st.sampled_from(["hybrid", "fabrik", "de"]))
def test_fuzzed_targets_give_finite_angles_inside_limits(target, q_prev, name):
    s = SOLVERS[name]
    q, info = s.solve(np.array(target), None if q_prev is None else np.array(q_prev))
    assert q.shape == (2,) and np.all(np.isfinite(q))
    assert np.all(q >= s.lo) and np.all(q <= s.hi)
    assert math.isfinite(info.error) and 0.0 <= info.error <= math.pi
    assert info.status in set(Status)
    if not np.all(np.isfinite(target)):
        assert info.status == Status.INVALID
    assert info.fabrik_iterations <= 15 and info.generations <= 6 and info.polish_steps <= 3
    assert info.iterations == sum(info.stage_iterations)


def test_inside_offset_circle_and_on_axis():
    s = SOLVERS["hybrid"]
    for t in ([0.0, 0.0, 3.0], [0.0, 0.01, 0.2], [0.01, 0.0, -2.0], [0.0, 0.0, 0.0]):
        q, info = s.solve(np.array(t))
        assert np.all(np.isfinite(q)) and np.all((q >= s.lo) & (q <= s.hi))
        assert info.status != Status.INVALID


def test_wrong_shapes_are_invalid_not_exceptions():
    s = SOLVERS["fabrik"]
    for t in ([1.0, 2.0], "abc", None, [[1, 2, 3], [4, 5, 6]]):
        q, info = s.solve(t, q_prev=[0.1, 0.2])
        assert info.status == Status.INVALID and np.all(np.isfinite(q))


@pytest.mark.parametrize("q_prev, found", [
    ([0.1, 0.2, 0.3], "found 3 values"), ([0.1], "found 1 value$"), ([], "found 0 values"),
    (np.zeros((1, 2)), r"found an array of shape \(1, 2\)"),
    (np.zeros((2, 1)), r"found an array of shape \(2, 1\)"), (0.5, "found 1 value$"),
    ("ab", "found str 'ab' \\(not numbers\\)"), ({"az": 0.1}, r"found dict .*not numbers"),
])
def test_wrong_length_warm_start_is_refused(q_prev, found):
    """issue 27: a q_prev that is not one angle per joint is one clear error (a
    GimbalJaxError naming both lengths), never broadcast, replaced or a NumPy traceback."""
    from gimbal_jax import GimbalJaxError
    from gimbal_jax.runtime import SolveInputError

    s = SOLVERS["hybrid"]
    with pytest.raises(SolveInputError,
                       match=r"^q_prev: expected 2 joint angles \(rad, one per joint\), "
                             + found) as e:
        s.solve(np.array([4.0, -1.0, 0.8]), q_prev)
    assert isinstance(e.value, GimbalJaxError) and "\n" not in str(e.value)
    # accepted: a list, a tuple, an array of the right length; None; non-finite entries
    for ok in ([0.1, 0.2], (0.1, 0.2), np.array([0.1, 0.2], np.float32), None,
               [math.nan, 0.2]):
        q, info = s.solve(np.array([4.0, -1.0, 0.8]), ok)
        assert q.shape == (2,) and info.status != Status.INVALID


def test_wrong_length_warm_start_refused_by_a_loaded_artifact(artifact):
    from gimbal_jax.runtime import SolveInputError

    s = load_solver(artifact)
    q, _ = s.solve(np.array([4.0, -1.0, 0.8]))
    with pytest.raises(SolveInputError, match="expected 2 joint angles .*found 3 values"):
        s.solve(np.array([4.0, -1.0, 0.8]), np.append(q, 0.0))


# ------------------------------------------------------------------ artifact verification

def test_load_verifies_and_solves(artifact, example_gimbal):
    s = load_solver(artifact, expected_chain=chain_arrays_from_config(example_gimbal))
    q, info = s.solve(np.array([4.0, -1.0, 0.8]))
    assert info.status == Status.OK and info.error <= 1e-6 and info.time_s > 0


def test_truncated_file(artifact, tmp_path):
    bad = tmp_path / "truncated.npz"
    bad.write_bytes(artifact.read_bytes()[: artifact.stat().st_size // 2])
    with pytest.raises(ArtifactError, match="truncated or corrupted"):
        load_solver(bad)


def test_corrupted_bytes(artifact, tmp_path):
    data = bytearray(artifact.read_bytes())
    rng = np.random.default_rng(0)
    for i in rng.integers(200, len(data) - 200, 20):
        data[i] ^= 0xFF
    bad = tmp_path / "corrupted.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(ArtifactError, match="corrupted|checksum"):
        load_solver(bad)


def _rewrite(src, dst, edit, fix_checksum):
    with np.load(src) as z:
        d = {k: z[k] for k in z.files}
    meta = json.loads(d.pop("metadata").tobytes())
    digest = d.pop("checksum")
    edit(d, meta)
    if fix_checksum:
        digest = np.frombuffer(checksum(d, meta).encode(), np.uint8)
    d["metadata"] = np.frombuffer(json.dumps(meta, sort_keys=True, separators=(",", ":"))
                                  .encode(), np.uint8)
    d["checksum"] = digest
    with open(dst, "wb") as fh:
        np.savez(fh, **d)


def test_checksum_mismatch(artifact, tmp_path):
    bad = tmp_path / "tampered.npz"
    _rewrite(artifact, bad, lambda d, m: d["selftest_targets"].__setitem__((0, 0), 9.0), False)
    with pytest.raises(ArtifactError, match="checksum mismatch"):
        load_solver(bad)


def test_wrong_format_version(artifact, tmp_path):
    art = read_artifact(artifact)
    bad = tmp_path / "v2.npz"
    meta = {k: v for k, v in art.metadata.items() if k not in ("format", "format_version")}
    write_artifact(str(bad), art.chain, art.arrays, meta, format_version=FORMAT_VERSION + 1)
    with pytest.raises(ArtifactError, match=f"format version {FORMAT_VERSION + 1}"):
        load_solver(bad)


def test_self_test_mismatch_is_refused(artifact, tmp_path):
    bad = tmp_path / "selftest.npz"
    _rewrite(artifact, bad, lambda d, m: d["selftest_fabrik_q"].__setitem__((0, 0), 0.5), True)
    with pytest.raises(ArtifactError, match="self-test failed: FABRIK seed"):
        load_solver(bad)


def test_geometry_mismatch(artifact):
    other = chain_arrays_from_config(make_gimbal(o2=(0.03, 0.0, 0.06)))
    with pytest.raises(ArtifactError, match="geometry mismatch.*origins"):
        load_solver(artifact, expected_chain=other)


def test_cli_verify_errors_are_one_line(artifact, tmp_path, run_cli):
    bad = tmp_path / "cut.npz"
    bad.write_bytes(artifact.read_bytes()[:1000])
    rc, _, err = run_cli(["export", "--verify", bad])
    assert_one_line_error(rc, err, "truncated or corrupted")
    cfg = tmp_path / "g.yaml"
    cfg.write_text((REPO / "configs" / "gimbal" / "misaligned.yaml").read_text())
    rc, _, err = run_cli(["export", "--verify", artifact, "--config", cfg])
    assert_one_line_error(rc, err, "geometry mismatch")
    rc, out, err = run_cli(["export", "--verify", artifact])
    assert rc == 0 and "OK" in out


# ------------------------------------------------------------------ standalone venv

@pytest.mark.slow
def test_runtime_in_fresh_venv_with_only_numpy(artifact, tmp_path, numpy_venv):
    """A venv without system site-packages, numpy from PyPI (conftest.numpy_venv), the
    runtime files alone."""
    py = numpy_venv
    src = tmp_path / "src" / "gimbal_jax"
    (src / "runtime").mkdir(parents=True)
    (src / "components").mkdir()
    pkg = REPO / "gimbal_jax"
    for f in ("__init__.py", "status.py", "limits.py", "names.py", "components/__init__.py",
              "components/xp.py", "components/bounds.py", "components/stall.py"):
        shutil.copy(pkg / f, src / f)
    for f in (pkg / "runtime").glob("*.py"):
        shutil.copy(f, src / "runtime" / f.name)
    code = textwrap.dedent(f"""
        import importlib.util, sys
        assert importlib.util.find_spec("jax") is None, "jax must not be installed here"
        assert importlib.util.find_spec("yaml") is None
        import numpy as np
        from gimbal_jax.runtime import load_solver, read_artifact
        s = load_solver({str(artifact)!r})       # runs the self-test vectors
        a = read_artifact({str(artifact)!r}).arrays
        for t, qp in zip(a["selftest_targets"], a["selftest_q_prev"]):
            q, info = s.solve(t, qp)
            assert np.all(np.isfinite(q)), (t, q)
        print("ok", np.__version__)
    """)
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONPATH"] = str(tmp_path / "src")
    out = subprocess.run([str(py), "-c", code], capture_output=True, text=True, env=env,
                         cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("ok")


# ------------------------------------------------------------------ DE's stall rule

#: scripted best-error sequences (rad, the initial error first) for the stall rule
STALL_SEQUENCES = [
    [0.5] * 12,                                           # never improves (out of reach)
    [0.5, 0.4, 0.3, 0.3, 0.3, 0.3, 0.3, 0.2, 0.2, 0.2, 0.2, 0.2],
    [0.5] + [0.5 - 1e-9 * g for g in range(1, 12)],       # creeps below stall_tol
    [0.5, 0.5, 0.5, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1],
    [0.5, 0.3, 0.3, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5, 1e-5],   # meets tol
    [0.5, 0.5, float("nan")] + [0.5] * 9,                 # NaN: stops the loop
]


def _scripted(errors):
    """(step, error) of a fake solver whose state is its step count and whose error after
    g steps is errors[g]."""
    return (lambda problem, s, *params: s + 1), (lambda s: errors[s])


@pytest.mark.parametrize("k,stall_tol", [(1, 1e-6), (2, 1e-6), (3, 0.0), (3, 0.05), (4, 1e-6)])
def test_stall_rule_loops_agree(k, stall_tol):
    """The JAX loop (solvers.common.iterate, under vmap over the sequences too) and the
    NumPy one (runtime.protocol.iterate) stop after the same number of steps on the same
    error sequences; without the rule both run to the tolerance or the budget."""
    from gimbal_jax.runtime.protocol import iterate as np_iterate
    from gimbal_jax.solvers.common import iterate as jax_iterate

    tol, budget = 1e-4, len(STALL_SEQUENCES[0]) - 1
    want = []
    for seq in STALL_SEQUENCES:
        step, error = _scripted(seq)
        run = np_iterate(step, error, None, 0, tol, budget, (k, stall_tol))
        off = np_iterate(step, error, None, 0, tol, budget)
        want.append(run.iterations)
        assert run.iterations <= off.iterations
        # the rule itself, on the sequence: k steps without an improvement > stall_tol
        ref, count = seq[0], 0
        for g in range(1, run.iterations + 1):
            ref, count = (seq[g], 0) if seq[g] < ref - stall_tol else (ref, count + 1)
        stopped_by_rule = run.iterations < off.iterations
        assert stopped_by_rule == (count >= k and run.error > tol), (seq, run)
    table = jnp.asarray(STALL_SEQUENCES)

    def one(errors):
        return jax_iterate(lambda p, s, q: s + 1, lambda s: errors[s], None, jnp.int32(0), None,
                           jnp.asarray(tol), budget, (k, stall_tol)).iterations

    assert [int(one(table[i])) for i in range(len(table))] == want
    np.testing.assert_array_equal(jax.jit(jax.vmap(one))(table), want)


def test_stall_rule_off_is_the_solver_without_it():
    """k = 0 builds the solver it built before the rule existed: the same static key (and
    so the same compiled program); k >= 1 is another solver."""
    from gimbal_jax.solvers import get_solver

    for name in ("de", "hybrid"):
        assert get_solver(name, stall_generations=0, stall_tol=1e-6).key == \
            get_solver(name).key
        assert get_solver(name, stall_generations=3, stall_tol=1e-6).key != \
            get_solver(name).key
    with pytest.raises(ValueError, match="stall_generations must be an integer >= 0"):
        get_solver("hybrid", stall_generations=-1)


def test_stall_rule_hybrid_equals_jax_on_targets_out_of_reach(chain64, example_gimbal):
    """The exporter's hard self-test targets (on the azimuth axis, behind, at the origin,
    1e12 m away: all out of the limits, the FABRIK seed already on them): with the stall
    rule (k = 3) JAX and the runtime both stop DE after 3 generations, CLAMPED, with the
    same error; the reachable targets are solved as without it."""
    from gimbal_jax.deploy.export import selftest_problems
    from gimbal_jax.solvers import get_solver, solve_batch

    chain = chain_arrays_from_config(example_gimbal)
    targets, q_prev, kinds = selftest_problems(chain)
    de = {"stall_generations": 3, "stall_tol": 1e-6}
    jres = solve_batch(get_solver("hybrid", **de), chain64, targets, q_prev, seed=0)
    rt = _rt(example_gimbal, "hybrid", de=de)
    assert rt.solver.stall == (3, 1e-6)
    for i, (t, qp) in enumerate(zip(targets, q_prev)):
        _, info = rt.solve(t, qp)
        assert info.status == int(jres.status[i]), kinds[i]
        if info.status == Status.CLAMPED:
            assert info.generations == int(jres.stage_iterations[i][1]) == 3, kinds[i]
            assert abs(info.error - float(jres.error[i])) <= 1e-6, kinds[i]
    assert sum(int(s) == Status.CLAMPED for s in jres.status) == 4


@pytest.mark.parametrize("de,fragment", [
    ({"stall_generations": -1}, "de.stall_generations = -1, expected 0"),
    ({"stall_generations": 1.5}, "de.stall_generations must be an integer"),
    ({"stall_tol": -1e-6}, "de.stall_tol = -1e-06, expected 0.0"),
    ({"stall_tol": float("nan")}, "de.stall_tol must be a finite number"),
])
def test_artifact_stall_rule_values_are_checked(example_gimbal, de, fragment):
    """A bad stall value in an artifact's parameters is one ArtifactError line naming the
    key; an artifact without the keys (written before the rule) runs DE without it."""
    sp = parse(SolverParams, {"name": "hybrid"})
    chain = chain_arrays_from_config(example_gimbal)
    p = resolved_params(sp, chain["origins"].shape[0])
    p["de"].update(de)
    with pytest.raises(ArtifactError, match=fragment.replace("(", r"\(")):
        RuntimeSolver(chain, p)
    for key in ("stall_generations", "stall_tol"):
        p["de"].pop(key)
    old = RuntimeSolver(chain, p)
    assert old.stall_generations == 0 and old.solver.stall is None
