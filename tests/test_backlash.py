"""The implicit-midpoint backlash contact (components/backlash.py)."""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gimbal_jax.components.backlash import contact_midpoint, contact_torque

H = 1e-4
WIDTH = math.radians(1.0)


def _cases(n=4000, seed=0, width=WIDTH):
    rng = np.random.default_rng(seed)
    d = rng.uniform(-1.5, 1.5, n) * 0.5 * max(width, 1e-3)
    sf = rng.normal(0.0, 1.0, n) * 1e-3 * rng.choice([1e-3, 1e-2, 1e-1, 1.0], n)
    mob = rng.uniform(1e3, 1e6, n)
    k = rng.choice([30.0, 300.0], n)
    c = rng.choice([2e-3, 0.0], n)
    return d, sf, mob, np.full(n, width), k, c


@pytest.mark.parametrize("width", [WIDTH, 0.0])
def test_solution_satisfies_the_midpoint_equations(width):
    """s = s_free − β τ̄ and τ̄ = τ_c(δ + s/2, s/h) (B1–B2), or the grazing case."""
    d, sf, mob, w, k, c = _cases(width=width)
    tau = contact_midpoint(d, sf, mob, w, k, c, H, np)
    beta = 0.5 * H * H * mob
    s = sf - beta * tau
    law = contact_torque(d + 0.5 * s, s / H, w, k, c, np)
    graze = np.isclose(np.abs(d + 0.5 * s), 0.5 * width, rtol=0, atol=1e-12) & (width > 0)
    np.testing.assert_allclose(tau[~graze], law[~graze], rtol=1e-9, atol=1e-9)
    # grazing: the midpoint sits on the flank and τ̄ lies between 0 and the damper's jump
    assert np.all(tau[graze] * np.sign(d[graze] + 0.5 * s[graze]) >= 0)
    # a tooth pushes, never pulls
    if width > 0:
        assert np.all(tau * np.sign(d + 0.5 * s) >= -1e-12)


def test_numpy_and_jax_agree():
    d, sf, mob, w, k, c = _cases(n=512)
    a = contact_midpoint(d, sf, mob, w, k, c, H, np)
    # the suite runs with x64 on (conftest.py)
    b = jax.jit(lambda *x: contact_midpoint(*x, H))(*(jnp.asarray(x) for x in
                                                       (d, sf, mob, w, k, c)))
    assert b.dtype == jnp.float64
    np.testing.assert_allclose(np.asarray(b), a, rtol=1e-12, atol=1e-15)


def _rebound(hw, start=0.0):
    """Rebound speed of a free rotor hitting a flank at 2 rad/s (no damping), stepped with
    h·ω_c = hw: the plant's relative path (rotor trapezoidal, load held)."""
    k, mu = 30.0, 1.0 / 7.4e-5
    h = hw / math.sqrt(k * mu)
    e = 0.5 * WIDTH
    delta, v = -start * 2.0 * h, 2.0          # rad, rad/s relative
    for _ in range(int(0.05 / h)):
        tau = float(contact_midpoint(np.array([delta]), np.array([h * v]), np.array([mu]),
                                     np.array([WIDTH]), np.array([k]), np.array([0.0]), h,
                                     np)[0])
        v_new = v - h * mu * tau
        delta += 0.5 * h * (v + v_new)
        v = v_new
        if delta < e and v < 0:
            break
    return -v


def test_lossless_impact_restitution_converges():
    """Inside the contact the midpoint rule conserves the spring's energy exactly; the
    only error is where the path crosses the flank (it depends on where in a step the
    crossing falls: the worst of several start offsets is taken), and it falls faster
    than h: the restitution of a lossless impact tends to 1.  At h·ω_c = 3 (an explicit
    spring diverges beyond 2) it stays bounded and never gains energy."""
    worst = {hw: max(abs(_rebound(hw, f) / 2.0 - 1.0) for f in np.linspace(0.0, 1.0, 7))
             for hw in (0.1, 0.05, 0.025)}
    assert worst[0.05] < 5e-4                    # the default plant: h·ω_c ≈ 0.06
    assert worst[0.025] < worst[0.1] / 4.0       # better than first order
    assert 0.0 < _rebound(3.0) <= 2.0 * (1 + 1e-12)
