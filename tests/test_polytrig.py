"""components.polytrig: sin/cos as polynomials, against NumPy's libm in float64."""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gimbal_jax.components.polytrig import sincos
from gimbal_jax.model.geometry import pointing_error, pointing_error_soa


def _grid(dtype):
    rng = np.random.default_rng(0)
    x = np.concatenate([np.linspace(-20.0, 20.0, 40001), rng.uniform(-1e3, 1e3, 20000),
                        np.arange(-12, 13) * (np.pi / 2),        # the quadrant edges
                        np.arange(-600, 601) * (np.pi / 2),
                        [0.0, -0.0, 1e-30, -1e-20, 1e-8, np.pi / 4, -np.pi / 4]])
    return x.astype(dtype)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("backend", ["numpy", "jax"])
def test_sincos_within_an_ulp_of_libm(dtype, backend):
    x = _grid(dtype)
    if backend == "jax":
        s, c = jax.jit(sincos)(jnp.asarray(x))
        s, c = np.asarray(s), np.asarray(c)
    else:
        s, c = sincos(x)
    assert s.dtype == dtype and c.dtype == dtype
    xs = x.astype(np.float64)
    ref_s, ref_c = np.sin(xs), np.cos(xs)        # float64 libm of the same inputs
    eps = np.finfo(dtype).eps
    assert np.max(np.abs(s - ref_s)) <= eps and np.max(np.abs(c - ref_c)) <= eps
    # near the zeros (|x| ≤ 20 rad) the error is relative too: 16 ulps of the value
    for got, ref in ((s, ref_s), (c, ref_c)):
        small = (np.abs(ref) < 1e-3) & (np.abs(xs) <= 20.0)
        assert np.all(np.abs(got[small] - ref[small]) <= 16 * eps * np.abs(ref[small]) + 1e-45)
    # tiny arguments: sin x = x, cos x = 1 exactly
    tiny = np.abs(xs) < 1e-9
    np.testing.assert_array_equal(s[tiny], x[tiny])
    np.testing.assert_array_equal(c[tiny], np.ones_like(x[tiny]))


def test_sincos_non_finite_is_nan_and_integer_input_refused():
    s, c = sincos(np.array([np.nan, np.inf, -np.inf, 0.5]))
    assert np.isnan(s[:3]).all() and np.isnan(c[:3]).all()
    assert s[3] == pytest.approx(np.sin(0.5), abs=1e-16)
    with pytest.raises(TypeError, match="float32 or float64"):
        sincos(np.arange(3))


def test_sincos_differentiates_as_sin_cos():
    x = jnp.linspace(-7.0, 7.0, 101)
    ds = jax.vmap(jax.grad(lambda v: sincos(v)[0]))(x)
    dc = jax.vmap(jax.grad(lambda v: sincos(v)[1]))(x)
    np.testing.assert_allclose(ds, np.cos(np.asarray(x)), atol=1e-14)
    np.testing.assert_allclose(dc, -np.sin(np.asarray(x)), atol=1e-14)


@pytest.mark.parametrize("which", ["chain32", "chain64"])
def test_population_error_matches_the_libm_path(which, request):
    """pointing_error_soa (polynomial sin/cos) = pointing_error (libm) to a few ulps."""
    chain = request.getfixturevalue(which)
    dtype = chain.origins.dtype
    rng = np.random.default_rng(3)
    lim = np.asarray(chain.limits)
    q = rng.uniform(lim[:, 0], lim[:, 1], (512, 2)).astype(dtype)
    target = jnp.asarray([2.0, -1.0, 0.7], dtype)
    soa = pointing_error_soa(chain, [jnp.asarray(q[:, i]) for i in range(2)], target)
    ref = pointing_error(chain, jnp.asarray(q), target)
    eps = float(jnp.finfo(dtype).eps)
    np.testing.assert_allclose(np.asarray(soa), np.asarray(ref), rtol=0, atol=16 * eps)
