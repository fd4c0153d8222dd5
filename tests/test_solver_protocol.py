"""The solver protocol is the only loop (issue 14): for every registered solver,
``solve`` is sanitise → ``init`` → ``step`` while ``error > tolerance`` (at most
``max_iterations``) → ``finish``, replayed here as a plain Python loop, lane by
lane; and ``step`` under ``jax.vmap`` equals ``step`` lane by lane.

One batch of N_SMALL lanes (cold starts, warm starts near the solution, which stop
early, and a non-finite target); the jitted pieces are shared per solver.
"""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import N_SMALL
from gimbal_jax.solvers import REGISTRY, Problem, batched_solve, get_solver
from gimbal_jax.solvers.common import Run, sanitize

ITERATIVE = sorted(n for n in REGISTRY if get_solver(n).finish is not None)


def test_only_the_closed_form_solver_is_not_iterative():
    assert sorted(set(REGISTRY) - set(ITERATIVE)) == ["analytic"]
    for name in ITERATIVE:
        s = get_solver(name)
        assert s.error is not None and s.tolerance is not None


@pytest.fixture(scope="module")
def lanes(reference):
    """(targets (N, 3), q_prev (N, 2), keys (N,)): lanes 0–3 cold, 4–6 warm near the
    exact solution, lane 7 a non-finite target."""
    targets = np.array(reference["targets"][:N_SMALL], copy=True)
    q_prev = np.zeros((N_SMALL, 2))
    q_prev[4:7] = reference["q_ref"][4:7] + np.array([1e-5, -2e-5])
    targets[7] = [np.nan, 1.0, 0.0]
    root = jax.random.key(0)
    keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(N_SMALL))
    return targets, q_prev, keys


@functools.lru_cache(maxsize=None)
def _pieces(name):
    """Jitted one-lane pieces of ``solve`` for solver ``name``."""
    solver = get_solver(name)

    def start(problem, key, params):
        problem, finite = sanitize(problem)
        state = solver.init(problem, key, params)
        return problem, finite, state, solver.error(state), solver.tolerance(params)

    def advance(problem, state, params):
        state = solver.step(problem, state, params)
        return state, solver.error(state)

    return (jax.jit(start), jax.jit(advance), jax.jit(solver.finish),
            jax.jit(jax.vmap(solver.step, in_axes=(0, 0, None))))


def _python_loop(name, problem, key, params):
    """``solve`` for one lane as a Python loop of init and step; also the init state."""
    solver = get_solver(name)
    start, advance, finish, _ = _pieces(name)
    problem, finite, state, err, tol = start(problem, key, params)
    state0, history, it = state, [], 0
    while it < solver.max_iterations and float(err) > float(tol):
        state, err = advance(problem, state, params)
        history.append(err)
        it += 1
    history += [history[-1] if history else err] * (solver.max_iterations - it)
    run = Run(state, err, jnp.int32(it), jnp.stack(history))
    return finish(problem, finite, run, params), problem, state0


def _stack(trees):
    return jax.tree.map(lambda *xs: jnp.stack(xs), *trees)


def _assert_trees_equal(a, b, what):
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y), err_msg=what)


@pytest.fixture(scope="module")
def replay(chain64, lanes):
    """name -> (per-lane results, sanitised problems, init states) of the Python loop,
    computed once per solver."""
    targets, q_prev, keys = lanes
    cache = {}

    def get(name):
        if name not in cache:
            params = get_solver(name).default_params()
            out = [_python_loop(name, Problem(chain64, jnp.asarray(targets[i]),
                                              jnp.asarray(q_prev[i])), keys[i], params)
                   for i in range(N_SMALL)]
            cache[name] = tuple([o[k] for o in out] for k in range(3))
        return cache[name]

    return get


@pytest.mark.parametrize("name", ITERATIVE)
def test_solve_is_a_python_loop_of_init_and_step(name, chain64, lanes, replay):
    targets, q_prev, keys = lanes
    solver = get_solver(name)
    batched = batched_solve(solver)(chain64, jnp.asarray(targets), jnp.asarray(q_prev), keys,
                                    solver.default_params())
    results, _, _ = replay(name)
    its = np.asarray(batched.iterations)
    assert its.max() > 0, "no lane iterated: the test says nothing"
    for i, r in enumerate(results):
        for field in r._fields:
            np.testing.assert_array_equal(np.asarray(getattr(batched, field)[i]),
                                          np.asarray(getattr(r, field)),
                                          err_msg=f"{name} lane {i}: {field}")


@pytest.mark.parametrize("name", ITERATIVE)
def test_step_under_vmap_equals_the_loop_over_lanes(name, chain64, lanes, replay):
    solver = get_solver(name)
    params = solver.default_params()
    _, advance, _, vstep = _pieces(name)
    _, problems, states = replay(name)
    batched = vstep(_stack(problems), _stack(states), params)
    looped = _stack([advance(p, s, params)[0] for p, s in zip(problems, states)])
    _assert_trees_equal(batched, looped, name)


@pytest.mark.parametrize("name", sorted(set(REGISTRY) - set(ITERATIVE)))
def test_closed_form_solve_is_its_init_and_step_a_fixed_point(name, chain64, lanes):
    targets, q_prev, keys = lanes
    solver = get_solver(name)
    params = solver.default_params()
    batched = batched_solve(solver)(chain64, jnp.asarray(targets), jnp.asarray(q_prev), keys,
                                    params)
    init = jax.jit(jax.vmap(lambda t, q, k: solver.init(Problem(chain64, t, q), k, params)))
    state = init(jnp.asarray(targets), jnp.asarray(q_prev), keys)
    np.testing.assert_array_equal(np.asarray(batched.q), np.asarray(state.q))
    np.testing.assert_array_equal(np.asarray(batched.status), np.asarray(state.status))
    problems = Problem(chain64, jnp.asarray(targets), jnp.asarray(q_prev))
    step = jax.vmap(solver.step, in_axes=(Problem(None, 0, 0), 0, None))
    _assert_trees_equal(step(problems, state, params), state, name)


def test_states_are_namedtuples(chain64, lanes):
    for name in REGISTRY:
        solver = get_solver(name)
        targets, q_prev, keys = lanes
        problem = Problem(chain64, jnp.asarray(targets[0]), jnp.asarray(q_prev[0]))
        state = jax.eval_shape(solver.init, problem, keys[0], solver.default_params())
        assert hasattr(type(state), "_fields"), (name, type(state))


def test_hybrid_composes_fabrik_and_de(chain64, lanes, replay):
    """The hybrid's seed is FABRIK's solve, and its step is DE's step."""
    hybrid, fabrik = get_solver("hybrid"), get_solver("fabrik")
    de = get_solver("de")
    targets, q_prev, keys = lanes
    params = hybrid.default_params()
    _, problems, states = replay("hybrid")
    fab = batched_solve(fabrik)(chain64, jnp.asarray(targets), jnp.asarray(q_prev), keys,
                                params.fabrik)
    for i in range(N_SMALL - 1):     # the last lane is the non-finite target
        s = states[i]
        np.testing.assert_array_equal(np.asarray(s.de.x[:, 0]), np.asarray(fab.q[i]))
        assert int(s.fabrik_iterations) == int(fab.iterations[i])
    _, advance, _, _ = _pieces("hybrid")
    _, de_advance, _, _ = _pieces("de")
    nxt, _ = advance(problems[0], states[0], params)
    de_nxt, _ = de_advance(problems[0], states[0].de, params.de)
    _assert_trees_equal(nxt.de, de_nxt, "hybrid step = DE step")
    assert de.step is not hybrid.step
