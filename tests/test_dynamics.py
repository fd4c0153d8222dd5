"""Rigid-body dynamics (model/dynamics.py) against the independent NumPy twin.

The JAX side derives M(q) and h(q, q̇, t) from the Lagrangian by autodiff; the
NumPy twin (twin/plant.py) uses the Jacobian form of M and recursive
Newton–Euler for h.  Agreement of the two, on both presets and with base
motion and an arbitrary gravity direction, is the main check here.
"""
from __future__ import annotations

import pathlib
import subprocess
import sys

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gimbal_jax.config import load_config
from gimbal_jax.model import forward
from gimbal_jax.model.dynamics import bias_torque, kinetic_energy, mass_matrix
from gimbal_jax.model.plant import plant_model_from_config, plant_model_to_numpy
from gimbal_jax.runtime import kinematics as np_kin
from gimbal_jax.twin import plant as np_plant

CONFIGS = pathlib.Path(__file__).resolve().parent.parent / "configs" / "gimbal"
PRESETS = ("two_axis", "three_axis")
N_Q = 8  # configurations per check (one compile per preset and dtype)

# jit once per module; vmapped over a small batch of configurations.  The bias h is
# evaluated op by op (XLA compiles the second-order autodiff of the three-joint
# Lagrangian for ~5 s, eager dispatch takes ~1 s for the batch); the plant runs it
# jitted (rigid_body_terms, test_plant.py's exact-rigid energy test)
_M = jax.jit(jax.vmap(mass_matrix, in_axes=(None, None, 0)))
_H = jax.vmap(bias_torque, in_axes=(None, None, 0, 0, 0, 0, 0))
_T = jax.jit(jax.vmap(kinetic_energy, in_axes=(None, None, 0, 0, 0)))
_FK = jax.jit(jax.vmap(forward, in_axes=(None, 0)))


def _need_x64():
    if not jax.config.jax_enable_x64:
        pytest.skip("needs float64 (jax_enable_x64)")


def _model(name, dtype):
    return plant_model_from_config(load_config(CONFIGS / f"{name}.yaml"), dtype=dtype)


def _samples(n, seed=0):
    rng = np.random.default_rng(seed)
    return dict(q=rng.uniform(-1.5, 1.5, (N_Q, n)), qd=rng.uniform(-3, 3, (N_Q, n)),
                wb=rng.uniform(-1, 1, (N_Q, 3)), wbd=rng.uniform(-5, 5, (N_Q, 3)),
                g=rng.normal(0, 6, (N_Q, 3)))


@pytest.mark.parametrize("name", PRESETS)
@pytest.mark.parametrize("dtype", [jnp.float32, jnp.float64])
def test_mass_matrix_symmetric_positive_definite(name, dtype):
    if dtype == jnp.float64:
        _need_x64()
    m = _model(name, dtype)
    M = np.asarray(_M(m.chain, m.bodies, jnp.asarray(_samples(m.n_joints)["q"], dtype)))
    assert M.dtype == np.dtype(dtype)
    np.testing.assert_array_equal(M, np.swapaxes(M, 1, 2))
    assert np.linalg.eigvalsh(M.astype(np.float64)).min() > 1e-6  # kg m^2


@pytest.mark.parametrize("name", PRESETS)
def test_autodiff_mass_matrix_equals_jacobian_form(name):
    _need_x64()
    m = _model(name, jnp.float64)
    p = plant_model_to_numpy(m)
    q = _samples(m.n_joints)["q"]
    M_jax = np.asarray(_M(m.chain, m.bodies, jnp.asarray(q)))
    M_np = np.stack([np_plant.mass_matrix(p, qi) for qi in q])
    np.testing.assert_allclose(M_jax, M_np, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", PRESETS)
def test_autodiff_bias_equals_newton_euler(name):
    """h(q, q̇, t) with Coriolis, centrifugal, gravity (any direction) and base motion."""
    _need_x64()
    m = _model(name, jnp.float64)
    p = plant_model_to_numpy(m)
    s = _samples(m.n_joints, seed=1)
    h_jax = np.asarray(_H(m.chain, m.bodies, *(jnp.asarray(s[k]) for k in
                                               ("q", "qd", "wb", "wbd", "g"))))
    h_np = np.stack([np_plant.bias_torque(p, s["q"][i], s["qd"][i], s["wb"][i], s["wbd"][i],
                                          s["g"][i]) for i in range(N_Q)])
    np.testing.assert_allclose(h_jax, h_np, rtol=1e-10, atol=1e-13)


@pytest.mark.parametrize("name", PRESETS)
def test_kinetic_energy_is_half_qd_M_qd(name):
    """Without base motion T = ½ q̇ᵀ M q̇ (M is the Hessian of a quadratic form)."""
    _need_x64()
    m = _model(name, jnp.float64)
    s = _samples(m.n_joints, seed=2)
    q, qd = jnp.asarray(s["q"]), jnp.asarray(s["qd"])
    T = np.asarray(_T(m.chain, m.bodies, q, qd, jnp.zeros((N_Q, 3))))
    M = np.asarray(_M(m.chain, m.bodies, q))
    np.testing.assert_allclose(T, 0.5 * np.einsum("bi,bij,bj->b", s["qd"], M, s["qd"]),
                               rtol=1e-12)


def test_azimuth_inertia_depends_on_elevation():
    """The elevation-dependent azimuth inertia appears by itself (the Lagrangian's
    coupling, model/dynamics.py)."""
    _need_x64()
    m = _model("two_axis", jnp.float64)
    q = np.zeros((N_Q, 2))
    q[:, 1] = np.linspace(-0.7, 1.5, N_Q)
    M = np.asarray(_M(m.chain, m.bodies, jnp.asarray(q)))
    assert np.ptp(M[:, 0, 0]) > 1e-6
    p = plant_model_to_numpy(m)
    np.testing.assert_allclose(M, np.stack([np_plant.mass_matrix(p, qi) for qi in q]),
                               rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("name", PRESETS)
def test_numpy_forward_kinematics_twin(name):
    _need_x64()
    m = _model(name, jnp.float64)
    chain = np_kin.chain_arrays_from_config(load_config(CONFIGS / f"{name}.yaml").gimbal)
    q = _samples(m.n_joints, seed=3)["q"]
    pose = _FK(m.chain, jnp.asarray(q))
    for i, qi in enumerate(q):
        ref = np_kin.forward(chain, qi)
        for a, b in zip(ref, pose):
            np.testing.assert_allclose(a, np.asarray(b)[i], rtol=0, atol=1e-14)


def test_runtime_imports_no_jax():
    code = ("import sys; import gimbal_jax.twin.plant, gimbal_jax.runtime.kinematics; "
            "from gimbal_jax.config import load_config; "
            "bad = [m for m in sys.modules if m == 'jax' or m.startswith('jax.')]; "
            "assert not bad, bad")
    subprocess.run([sys.executable, "-c", code], check=True)


# --------------------------------------------------------------------------- closed form

def _lin(chain, bodies, *args):
    """The closed-form linearisation as arrays, evaluated op by op (not jitted): XLA
    takes ~20 s to compile the unrolled three-joint closed form on the 2-core CPU,
    eager dispatch ~1 s for the three samples.  The jitted path is what the plant
    runs (``plant_rollout``, test_plant.py, test_multirate.py); JAX's jit/eager
    equivalence is checked in test_plant.py::test_jit_equals_no_jit."""
    from gimbal_jax.model.dynamics import linearisation_arrays, rigid_linearisation
    return linearisation_arrays(rigid_linearisation(chain, bodies, *args))


@pytest.mark.parametrize("preset", ("two_axis", "three_axis", "misaligned"))
def test_closed_form_linearisation_matches_lagrangian_and_twin(preset):
    """rigid_linearisation (closed form + forward mode) gives the autodiff Lagrangian's
    M and h to round-off, and every derivative equals the twin's analytic one."""
    _need_x64()
    from gimbal_jax.model.dynamics import rigid_body_terms
    m = plant_model_from_config(load_config(CONFIGS / f"{preset}.yaml"), dtype=jnp.float64)
    p = plant_model_to_numpy(m)
    rng = np.random.default_rng(3)
    n = m.n_joints
    for _ in range(3):
        q, qd = rng.normal(size=n), rng.normal(size=n)
        wb, wbd, g = 0.3 * rng.normal(size=3), rng.normal(size=3), np.array([0.4, -1.0, -9.7])
        args = [jnp.asarray(x) for x in (q, qd, wb, wbd, g)]
        lin = _lin(m.chain, m.bodies, *args)
        M, h = rigid_body_terms(m.chain, m.bodies, *args)
        np.testing.assert_allclose(lin["mass"], M, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(lin["bias"], h, rtol=1e-10, atol=1e-11)
        ref = np_plant.linearisation(p, q, qd, wb, wbd, g)
        for key, val in ref.items():
            np.testing.assert_allclose(np.asarray(lin[key]), val, rtol=1e-10, atol=1e-12,
                                       err_msg=key)


def test_linearised_terms_are_first_order():
    """The continued M and h err by O(Δ²): halving the step quarters the error."""
    _need_x64()
    from gimbal_jax.model.dynamics import (linearised_terms, rigid_body_terms,
                                           rigid_linearisation)
    m = plant_model_from_config(load_config(CONFIGS / "three_axis.yaml"), dtype=jnp.float64)
    q, qd = jnp.array([0.3, -0.4, 0.2]), jnp.array([1.0, -0.5, 0.7])
    wb, wbd, g = jnp.array([0.1, 0.05, -0.2]), jnp.zeros(3), jnp.array([0.0, 0.0, -9.81])
    lin = rigid_linearisation(m.chain, m.bodies, q, qd, wb, wbd, g)
    direction = jnp.array([1.0, -2.0, 0.5])
    errs = []
    for eps in (1e-2, 5e-3):
        dq, dqd = eps * direction, 10 * eps * direction
        M1, h1 = rigid_body_terms(m.chain, m.bodies, q + dq, qd + dqd, wb, wbd, g)
        Ml, hl = linearised_terms(lin, q + dq, qd + dqd)
        errs.append((float(jnp.abs(M1 - Ml).max()), float(jnp.abs(h1 - hl).max())))
    for a, b in zip(*errs):
        assert 3.0 < a / b < 5.0, errs
