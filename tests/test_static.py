"""Trace-time known zeros and ones (model/static.py): dropped exactly, and only when known."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gimbal_jax.model import static
from gimbal_jax.model.dynamics import Bodies, rigid_linearisation
from gimbal_jax.model.geometry import camera_ray


def test_known_values_are_dropped_and_tracers_kept():
    seen = {}

    def f(x):
        seen["zero"] = static.mul(np.float32(0.0), x)
        seen["one"] = static.mul(x, 1.0)
        seen["sum"] = static.total([0.0, np.zeros(()), x, 0.0])
        seen["none"] = static.total([0.0, np.float64(0.0)])
        seen["neg"] = static.diff(0.0, x)
        seen["traced"] = static.known_scalar(x)
        return x

    jax.jit(f)(jnp.float32(2.0))
    assert seen["zero"] == 0.0 and isinstance(seen["zero"], float)
    assert isinstance(seen["one"], jax.core.Tracer) and isinstance(seen["sum"], jax.core.Tracer)
    assert seen["none"] == 0.0 and seen["traced"] is None
    assert static.mul(np.float32(3.0), np.float32(2.0)) == 6.0     # both known: a number
    assert static.diff(np.float64(5.0), 0.0) == 5.0
    assert static.known_scalar(np.ones(2)) is None                  # arrays are not scalars


def _as(tree, fn):
    return jax.tree.map(fn, tree)


def test_constant_geometry_gives_the_traced_values_with_fewer_operations(chain64):
    """The same chain closed over as NumPy constants (as run_batch compiles shared case
    leaves in) or passed as arguments: the same camera ray and rigid-body linearisation
    to round-off, and the constant one compiles to far fewer multiplications."""
    bodies = Bodies(mass=np.array([0.35, 0.25]), com=np.array([[0.015, 0, 0.03],
                                                               [0.005, 0, 0.002]]),
                    inertia=np.stack([np.diag([6e-4, 5e-4, 4e-4]),
                                      np.diag([1.5e-4, 2.5e-4, 2.5e-4])]))
    chain_np = _as(chain64, np.asarray)
    q = jnp.array([[0.3, -0.2], [1.1, 0.7]])
    qd = jnp.array([[0.5, -1.5], [2.0, 0.1]])
    w, wd, g = jnp.array([0.01, -0.02, 0.03]), jnp.array([0.1, 0.0, -0.2]), \
        jnp.array([0.0, 0.0, -9.81])

    def lin(chain, bod, q, qd):
        return jax.vmap(lambda a, b: rigid_linearisation(chain, bod, a, b, w, wd, g))(q, qd)

    const = jax.jit(lambda q, qd: lin(chain_np, bodies, q, qd))
    traced = jax.jit(lin)
    bodies_j = _as(bodies, jnp.asarray)
    a, b = const(q, qd), traced(chain64, bodies_j, q, qd)
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-12, atol=1e-15)
    ray_c = jax.jit(lambda q: camera_ray(chain_np, q))(q)
    ray_t = jax.jit(camera_ray)(chain64, q)
    for x, y in zip(ray_c, ray_t):
        np.testing.assert_allclose(np.asarray(x), np.asarray(y), rtol=1e-14, atol=1e-16)

    count = lambda text: text.count(" multiply(")
    n_const = count(const.lower(q, qd).as_text(dialect="hlo"))
    n_traced = count(traced.lower(chain64, bodies_j, q, qd).as_text(dialect="hlo"))
    assert n_const < 0.6 * n_traced, (n_const, n_traced)


def test_a_base_known_to_be_still_gives_the_same_linearisation_with_fewer_operations(chain64):
    """ω_b = ω̇_b = 0 known at trace time (NumPy zeros: a fixed-base batch's shared leaves)
    or traced: the same rigid-body linearisation bit for bit — only products with exact
    zeros are left out (the base-rate columns of M_ext) — from a program with about half the
    multiplications."""
    bodies = Bodies(mass=np.array([0.35, 0.25]), com=np.array([[0.015, 0, 0.03],
                                                               [0.005, 0, 0.002]]),
                    inertia=np.stack([np.diag([6e-4, 5e-4, 4e-4]),
                                      np.diag([1.5e-4, 2.5e-4, 2.5e-4])]))
    q = jnp.array([[0.3, -0.2], [1.1, 0.7]])
    qd = jnp.array([[0.5, -1.5], [2.0, 0.1]])
    g = jnp.array([0.0, 0.0, -9.81])
    zero = np.zeros(3)

    def lin(q, qd, w, wd):
        return jax.vmap(lambda a, b: rigid_linearisation(chain64, bodies, a, b, w, wd, g))(q, qd)

    still = jax.jit(lambda q, qd: lin(q, qd, zero, zero))
    traced = jax.jit(lin)
    a, b = still(q, qd), traced(q, qd, jnp.asarray(zero), jnp.asarray(zero))
    for x, y in zip(jax.tree.leaves(a), jax.tree.leaves(b)):
        np.testing.assert_array_equal(np.asarray(x), np.asarray(y))
    moving = traced(q, qd, jnp.array([0.01, -0.02, 0.03]), jnp.array([0.1, 0.0, -0.2]))
    assert not np.array_equal(np.asarray(moving.bias), np.asarray(a.bias))  # ω_b does enter
    count = lambda text: text.count(" multiply(")
    n_still = count(still.lower(q, qd).as_text(dialect="hlo"))
    n_traced = count(traced.lower(q, qd, zero, zero).as_text(dialect="hlo"))
    assert n_still < 0.6 * n_traced, (n_still, n_traced)   # measured: 946 against 1,774
