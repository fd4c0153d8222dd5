"""The solver family, parametrised over the registry: a newly registered solver is
tested the moment it is registered.  One batch shape (N_SMALL) per test kind, so
each solver compiles a handful of times per session."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import CONFIGS, N_SMALL
from gimbal_jax.config import load_config
from gimbal_jax.model import chain_from_config, pointing_error
from gimbal_jax.solvers import (REGISTRY, Problem, UnknownSolver, batched_solve, get_solver,
                                solve_batch, tracker)
from gimbal_jax.status import Status

#: p95 pointing error (rad) each solver must reach on the small reference set,
#: at its default (paper) budget.  PSO and GA are loose: they are reported as
#: they are, not tuned (bench ik gives the full picture).
ACCURACY = {"analytic": 1e-9, "fabrik": 1e-4, "ccd": 1e-4, "dls": 1e-4, "hybrid": 1e-6,
            "de": 2e-3, "pso": 1e-2, "ga": 5e-2}
ITERATIVE = ["fabrik", "ccd", "dls", "hybrid", "de", "pso", "ga"]


def test_every_registered_solver_has_an_accuracy_bound():
    assert set(REGISTRY) == set(ACCURACY)


@pytest.fixture(scope="module")
def small(reference):
    return reference["targets"][:N_SMALL], reference["q_ref"][:N_SMALL]


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_accuracy_and_limits(name, chain64, small):
    targets, q_ref = small
    res = solve_batch(get_solver(name), chain64, targets)
    err = np.asarray(res.error)
    assert np.percentile(err, 95) <= ACCURACY[name], err
    q = np.asarray(res.q)
    lim = np.asarray(chain64.limits)
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    # the reported error is the true pointing error of the returned angles
    true = jax.vmap(lambda qq, t: pointing_error(chain64, qq, t))(res.q, jnp.asarray(targets))
    np.testing.assert_allclose(err, np.asarray(true), rtol=1e-6, atol=1e-12)
    assert res.history.shape == (N_SMALL, get_solver(name).max_iterations)
    assert np.all(np.asarray(res.evaluations) >= 1)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_bad_targets_give_status_not_nan(name, chain64, small):
    targets = np.array(small[0], copy=True)
    targets[1] = [np.nan, 0.0, 1.0]
    targets[3] = [np.inf, -np.inf, 0.0]
    targets[5] = [0.0, 0.0, 0.0]            # at the azimuth origin
    res = solve_batch(get_solver(name), chain64, targets)
    q = np.asarray(res.q)
    assert np.all(np.isfinite(q)), q
    lim = np.asarray(chain64.limits)
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    st = np.asarray(res.status)
    assert st[1] == Status.INVALID and st[3] == Status.INVALID
    assert np.all(np.isfinite(np.asarray(res.error)))
    # one bad lane does not spoil the others
    clean = solve_batch(get_solver(name), chain64, np.asarray(small[0]))
    for i in (0, 2, 4, 6, 7):
        np.testing.assert_allclose(q[i], np.asarray(clean.q)[i], atol=1e-12)


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_limits_never_violated_for_targets_outside_them(name, chain64):
    # behind and steeply below the gimbal: outside the azimuth/elevation limits
    targets = np.array([[-5.0, 0.01, 0.0], [-5.0, -0.01, 0.0], [1.0, 0.0, -5.0],
                        [0.2, 0.0, -3.0], [-2.0, 0.05, -1.0], [3.0, 0.0, 0.0],
                        [0.0, 2.0, 2.0], [-0.5, -0.1, -4.0]])
    res = solve_batch(get_solver(name), chain64, targets)
    q = np.asarray(res.q)
    lim = np.asarray(chain64.limits)
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])
    assert np.all(np.isfinite(np.asarray(res.error)))


@pytest.mark.parametrize("name", sorted(REGISTRY))
def test_no_retrace_on_second_call(name, chain64, small, count_compiles):
    solver = get_solver(name)
    solve_batch(solver, chain64, small[0])
    with count_compiles() as c:
        solve_batch(solver, chain64, small[0] + 0.01, seed=3)
    assert c["n"] == 0


@pytest.mark.parametrize("name", ITERATIVE)
def test_jit_equals_no_jit(name, chain64, small):
    solver = get_solver(name)
    problem = Problem(chain64, jnp.asarray(small[0][2]), jnp.zeros(2))
    key = jax.random.key(7)
    params = solver.default_params()
    jitted = jax.jit(solver.solve)(problem, key, params)
    with jax.disable_jit():
        eager = solver.solve(problem, key, params)
    np.testing.assert_allclose(np.asarray(jitted.q), np.asarray(eager.q), atol=1e-9)
    assert int(jitted.iterations) == int(eager.iterations)
    assert int(jitted.status) == int(eager.status)


def _vary(name, params):
    """The same params pytree with a leading axis of 3 values of one continuous parameter.

    The values are set into the stacked leaves (``.at[:].set``), which keeps each
    leaf's dtype and weak type: a lane ``x[i]`` then has exactly the avals of
    ``default_params()``, so the one-target ``jit(solver.solve)`` below is the
    program test_jit_equals_no_jit compiled (no second compile per solver)."""
    stack = lambda tree: jax.tree.map(lambda x: jnp.stack([x, x, x]), tree)
    p = stack(params)
    put = lambda x, values: x.at[:].set(jnp.asarray(values, x.dtype))
    if name == "hybrid":
        return p._replace(de=p.de._replace(F=put(p.de.F, [0.5, 0.8, 0.9])),
                          spread=put(p.spread, [0.001, 0.01, 0.1]))
    if name == "de":
        return p._replace(F=put(p.F, [0.5, 0.8, 0.9]), CR=put(p.CR, [0.3, 0.9, 1.0]))
    if name == "pso":
        return p._replace(inertia=put(p.inertia, [0.4, 0.7298, 0.9]))
    if name == "ga":
        return p._replace(eta_c=put(p.eta_c, [2.0, 15.0, 30.0]))
    return p._replace(tol=put(p.tol, [1e-2, 1e-4, 1e-6]))


@pytest.mark.parametrize("name", ITERATIVE)
def test_vmap_over_parameters_equals_loop(name, chain64, small):
    solver = get_solver(name)
    params = _vary(name, solver.default_params())
    target = np.repeat(small[0][4:5], 3, axis=0)
    keys = jax.random.split(jax.random.key(1), 3)
    q0 = jnp.zeros((3, 2))
    fn = batched_solve(solver, params_batched=True)
    batched = fn(chain64, jnp.asarray(target), q0, keys, params)
    one = jax.jit(solver.solve)
    for i in range(3):
        p_i = jax.tree.map(lambda x: x[i], params)
        r = one(Problem(chain64, jnp.asarray(target[i]), q0[i]), keys[i], p_i)
        np.testing.assert_allclose(np.asarray(batched.q[i]), np.asarray(r.q), atol=1e-9)
        assert int(batched.iterations[i]) == int(r.iterations)


@pytest.mark.parametrize("name", ["fabrik", "ccd", "dls", "hybrid"])
def test_warm_start_at_solution_needs_no_iterations(name, chain64, small):
    targets, q_ref = small
    res = solve_batch(get_solver(name), chain64, targets, q_prev=q_ref)
    assert np.all(np.asarray(res.iterations) == 0)
    assert np.all(np.asarray(res.status) == Status.OK)


def test_concrete_chain_compiled_in_equals_the_traced_chain(chain64, small):
    """solve_batch compiles a concrete chain in (``specialised_solve``: its zero offsets
    and coordinate axes fold away); the generic program with the chain traced
    (``batched_solve``) gives the same solutions to round-off, the same counts."""
    solver = get_solver("hybrid")
    targets = jnp.asarray(small[0])
    root = jax.random.key(3)
    keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.arange(N_SMALL))
    q0 = jnp.zeros((N_SMALL, 2))
    fixed = solve_batch(solver, chain64, targets, q0, keys=keys)
    traced = batched_solve(solver)(chain64, targets, q0, keys, solver.default_params())
    np.testing.assert_allclose(np.asarray(fixed.q), np.asarray(traced.q), atol=1e-9)
    np.testing.assert_allclose(np.asarray(fixed.error), np.asarray(traced.error), atol=1e-12)
    for name in ("iterations", "status", "evaluations"):
        np.testing.assert_array_equal(np.asarray(getattr(fixed, name)),
                                      np.asarray(getattr(traced, name)), err_msg=name)


def test_traced_chain_runs_the_generic_program(chain64, small):
    """Inside jit the chain is traced: solve_batch falls back to batched_solve."""
    solver = get_solver("analytic")
    targets = jnp.asarray(small[0])
    inside = jax.jit(lambda c: solve_batch(solver, c, targets).q)(chain64)
    np.testing.assert_allclose(np.asarray(inside),
                               np.asarray(solve_batch(solver, chain64, targets).q), atol=1e-12)


def test_tracking_scan_equals_sequential_loop(chain64):
    solver = get_solver("hybrid")
    t = np.linspace(0.0, 1.0, 6)
    targets = np.stack([5 * np.cos(t), 5 * np.sin(t), 0.5 + 0 * t], axis=1)
    key = jax.random.key(4)
    params = solver.default_params()
    out = tracker(solver)(chain64, jnp.asarray(targets), jnp.zeros(2), key, params)
    one = jax.jit(solver.solve)
    q = jnp.zeros(2)
    for i in range(len(t)):
        r = one(Problem(chain64, jnp.asarray(targets[i]), q), jax.random.fold_in(key, i), params)
        np.testing.assert_allclose(np.asarray(out.q[i]), np.asarray(r.q), atol=1e-12)
        q = r.q
    assert np.all(np.asarray(out.error) < 1e-6)


def test_float32_chain_stays_float32_and_reaches_tolerance(chain32, small):
    res = solve_batch(get_solver("hybrid"), chain32, small[0])
    assert res.q.dtype == jnp.float32 and res.error.dtype == jnp.float32
    assert np.percentile(np.asarray(res.error), 95) <= 2e-5


def test_three_axis_chain_solved_with_roll_weight():
    chain = chain_from_config(load_config(CONFIGS / "three_axis.yaml").gimbal,
                              dtype=jnp.float64)
    solver = get_solver("hybrid")
    params = solver.default_params()
    params = params._replace(de=params.de._replace(
        weights=params.de.weights._replace(roll=jnp.asarray(0.1))))
    targets = np.array([[4.0, 1.0, 0.5], [3.0, -2.0, 1.0], [6.0, 0.5, -1.0], [2.0, 2.0, 0.2]])
    res = solve_batch(solver, chain, targets, params=params)
    assert np.all(np.asarray(res.error) < 1e-4)


def test_unknown_solver_names_the_alternatives():
    with pytest.raises(UnknownSolver, match="did you mean 'hybrid'"):
        get_solver("hybird")


def test_bad_static_configuration_is_rejected():
    with pytest.raises(ValueError, match="strategy"):
        get_solver("de", strategy="rand2exp")
    with pytest.raises(ValueError, match="bound rule"):
        get_solver("de", bound_rule="wrap")
    with pytest.raises(ValueError, match="population"):
        get_solver("de", pop_size=3)
