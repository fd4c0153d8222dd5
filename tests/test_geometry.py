"""Kinematic model: properties of rotations, FK, LOS, pointing error, Jacobian, roll.

Functions are jitted once at module level and called with fixed shapes, so each
compiles once per dtype for the whole module.
"""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import CONFIGS, N_SMALL, REPO
from gimbal_jax.config import load_config
from gimbal_jax.model import (angle_between, camera_ray, chain_from_config, clamp_to_limits,
                              forward, limit_margin, los_jacobian, pointing_error,
                              roll_error, rotation, within_limits)
from gimbal_jax.solvers import analytic_ik, get_solver, solve_batch
from gimbal_jax.status import Status

SETTINGS = settings(max_examples=40, deadline=None,
                    suppress_health_check=[HealthCheck.too_slow])

rotation_j = jax.jit(rotation)
forward_j = jax.jit(forward)
camera_ray_j = jax.jit(camera_ray)
pointing_error_j = jax.jit(pointing_error)
los_jacobian_j = jax.jit(los_jacobian)
roll_error_j = jax.jit(roll_error)
ik_j = jax.jit(analytic_ik)

unit = st.tuples(*[st.floats(-1, 1) for _ in range(3)]).filter(
    lambda v: math.hypot(*v) > 0.1).map(lambda v: np.asarray(v) / np.linalg.norm(v))
angles = st.floats(-4 * math.pi, 4 * math.pi)
fractions = st.tuples(st.floats(0, 1), st.floats(0, 1))


def q_inside(chain, frac, margin=1e-3):
    """Joint angles at fractions ``frac`` of each joint's range (float64)."""
    lim = np.asarray(chain.limits, np.float64)
    lo, hi = lim[:, 0] + margin, lim[:, 1] - margin
    return lo + np.asarray(frac) * (hi - lo)


@pytest.fixture(scope="module")
def chain3():
    return chain_from_config(load_config(CONFIGS / "three_axis.yaml").gimbal,
                             dtype=jnp.float64)


# ---------------------------------------------------------------------------- rotations

@pytest.mark.parametrize("dtype, tol", [(jnp.float64, 1e-13), (jnp.float32, 2e-6)])
@SETTINGS
@given(axis=unit, angle=angles)
def test_rotation_is_orthonormal_with_det_one(dtype, tol, axis, angle):
    R = np.asarray(rotation_j(jnp.asarray(axis, dtype), jnp.asarray(angle, dtype)))
    assert R.dtype == dtype
    R64 = R.astype(np.float64)
    np.testing.assert_allclose(R64 @ R64.T, np.eye(3), atol=tol)
    assert abs(np.linalg.det(R64) - 1.0) < tol
    # the axis is fixed by the rotation
    np.testing.assert_allclose(R64 @ axis, axis, atol=10 * tol)


@SETTINGS
@given(axis=unit, a=angles, b=angles)
def test_rotation_composes_about_one_axis(axis, a, b):
    Ra, Rb, Rab = (np.asarray(rotation_j(jnp.asarray(axis), jnp.asarray(x)))
                   for x in (a, b, a + b))
    np.testing.assert_allclose(Ra @ Rb, Rab, atol=1e-12)


def test_rotation_about_z_is_right_handed():
    R = np.asarray(rotation_j(jnp.array([0.0, 0.0, 1.0]), jnp.asarray(math.pi / 2)))
    np.testing.assert_allclose(R @ [1.0, 0, 0], [0, 1.0, 0], atol=1e-15)


# ------------------------------------------------------------------- forward kinematics

def test_forward_matches_an_independent_numpy_chain(chain64):
    """FK against a NumPy product of homogeneous transforms
    (docs/conventions.md#kinematic-chain)."""
    def rot_np(a, t):
        K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
        return np.eye(3) + math.sin(t) * K + (1 - math.cos(t)) * K @ K

    def homog(R, p):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, p
        return T

    ch = {k: np.asarray(v) for k, v in chain64._asdict().items()}
    for q in ([0.0, 0.0], [0.7, -0.3], [-2.5, 1.2]):
        T = np.eye(4)
        for i in range(2):
            T = T @ homog(np.eye(3), ch["origins"][i]) @ homog(rot_np(ch["axes"][i], q[i]),
                                                               np.zeros(3))
        cam = (T @ np.append(ch["cam_origin"], 1.0))[:3]
        los = T[:3, :3] @ ch["cam_los"]
        pose = forward_j(chain64, jnp.asarray(q))
        np.testing.assert_allclose(pose.camera, cam, atol=1e-15)
        np.testing.assert_allclose(pose.los, los, atol=1e-15)
        np.testing.assert_allclose(pose.rotation, T[:3, :3], atol=1e-15)


def test_forward_conventions_of_the_example(chain64):
    """Azimuth about +z; positive elevation turns the LOS towards −z
    (docs/conventions.md#frames)."""
    cam, los = camera_ray_j(chain64, jnp.array([0.0, 0.0]))
    np.testing.assert_allclose(cam, [0.05, 0.0, 0.06], atol=1e-15)
    np.testing.assert_allclose(los, [1.0, 0.0, 0.0], atol=1e-15)
    _, los = camera_ray_j(chain64, jnp.array([math.pi / 2, 0.0]))
    np.testing.assert_allclose(los, [0.0, 1.0, 0.0], atol=1e-15)
    _, los = camera_ray_j(chain64, jnp.array([0.0, 0.3]))
    assert los[2] < 0
    pose = forward_j(chain64, jnp.array([0.3, 0.4]))
    assert pose.joint_positions.shape == (2, 3) and pose.joint_rotations.shape == (2, 3, 3)


@pytest.mark.parametrize("dtype, err_tol, q_tol", [(jnp.float64, 1e-9, 1e-9),
                                                   (jnp.float32, 2e-5, 1e-4)])
@SETTINGS
@given(frac=fractions, s=st.floats(0.5, 20.0))
def test_fk_of_ik_points_at_reachable_targets(example_gimbal, dtype, err_tol, q_tol, frac, s):
    chain = chain_from_config(example_gimbal, dtype=dtype)
    chain64 = chain_from_config(example_gimbal, dtype=jnp.float64)
    q_true = q_inside(chain64, frac)
    cam, los = camera_ray_j(chain64, jnp.asarray(q_true))
    target = np.asarray(cam) + s * np.asarray(los)
    # cold start: points at the target, inside the limits
    q, status = ik_j(chain, jnp.asarray(target, dtype), jnp.zeros(2, dtype))
    assert int(status) == Status.OK
    err = float(pointing_error_j(chain64, jnp.asarray(q, jnp.float64), jnp.asarray(target)))
    assert err <= err_tol
    # warm start near the true angles: recovers them (two-branch ambiguity removed)
    q, status = ik_j(chain, jnp.asarray(target, dtype), jnp.asarray(q_true + 0.01, dtype))
    assert int(status) == Status.OK
    np.testing.assert_allclose(np.asarray(q, np.float64), q_true, atol=q_tol)


# ------------------------------------------------------------------------ pointing error

@SETTINGS
@given(frac=fractions, delta_exp=st.floats(-12, -3), d=st.floats(0.5, 20.0),
       spin=st.floats(0, 2 * math.pi))
def test_pointing_error_is_exact_near_zero(chain64, frac, delta_exp, d, spin):
    """A target off the LOS by a tiny known angle δ gives δ (atan2 form, not arccos)."""
    delta = 10.0 ** delta_exp
    q = q_inside(chain64, frac)
    cam, los = (np.asarray(v) for v in camera_ray_j(chain64, jnp.asarray(q)))
    p = np.cross(los, [0.3, -0.5, 0.8])
    p /= np.linalg.norm(p)
    p = math.cos(spin) * p + math.sin(spin) * np.cross(los, p)  # any direction ⊥ LOS
    target = cam + d * (math.cos(delta) * los + math.sin(delta) * p)
    err = float(pointing_error_j(chain64, jnp.asarray(q), jnp.asarray(target)))
    # relative accuracy limited by rounding of target − camera (~1e-16 · d / (d δ))
    assert abs(err - delta) <= 1e-6 * delta + 1e-15


def test_angle_between_edge_cases():
    a = jnp.array([1.0, 2.0, 3.0])
    assert float(angle_between(a, a)) == 0.0
    assert float(angle_between(a, 5 * a)) == 0.0
    assert float(angle_between(a, -a)) == pytest.approx(math.pi, abs=1e-15)
    assert float(angle_between(jnp.array([1.0, 0, 0]), jnp.array([0, 1.0, 0]))) == \
        pytest.approx(math.pi / 2, abs=1e-15)
    # arccos of the normalised dot product cannot resolve 1e-9 rad; atan2 can
    b = jnp.array([1.0, 1e-9, 0.0])
    assert float(angle_between(jnp.array([1.0, 0, 0]), b)) == pytest.approx(1e-9, rel=1e-12)


# -------------------------------------------------------------------------- Jacobian

@SETTINGS
@given(frac=fractions)
def test_los_jacobian_matches_central_differences(chain64, frac):
    q = q_inside(chain64, frac)
    J = np.asarray(los_jacobian_j(chain64, jnp.asarray(q)))
    assert J.shape == (3, 2)
    h = 1e-6
    fd = np.empty((3, 2))
    for i in range(2):
        e = np.zeros(2)
        e[i] = h
        plus = np.asarray(camera_ray_j(chain64, jnp.asarray(q + e))[1])
        minus = np.asarray(camera_ray_j(chain64, jnp.asarray(q - e))[1])
        fd[:, i] = (plus - minus) / (2 * h)
    np.testing.assert_allclose(J, fd, atol=1e-8)


def test_los_jacobian_three_axis_matches_central_differences(chain3):
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = q_inside(chain3, rng.uniform(0, 1, 3))
        J = np.asarray(los_jacobian_j(chain3, jnp.asarray(q)))
        assert J.shape == (3, 3)
        h = 1e-6
        for i in range(3):
            e = np.zeros(3)
            e[i] = h
            fd = (np.asarray(camera_ray_j(chain3, jnp.asarray(q + e))[1])
                  - np.asarray(camera_ray_j(chain3, jnp.asarray(q - e))[1])) / (2 * h)
            np.testing.assert_allclose(J[:, i], fd, atol=1e-8)


# -------------------------------------------------------------------------------- roll

@SETTINGS
@given(az=st.floats(-2.9, 2.9), el=st.floats(-0.75, 1.35))
def test_roll_error_is_zero_for_the_upright_two_axis_camera(chain64, az, el):
    # the example camera has the default up = +z of the elevation frame
    assert float(roll_error_j(chain64, jnp.asarray([az, el]))) == pytest.approx(0.0, abs=1e-12)


@SETTINGS
@given(yaw=st.floats(-2.9, 2.9), roll=st.floats(-0.5, 0.5))
def test_roll_error_equals_applied_roll_on_three_axis(chain3, yaw, roll):
    got = float(roll_error_j(chain3, jnp.asarray([yaw, roll, 0.0])))
    assert got == pytest.approx(roll, abs=1e-12)


def test_roll_error_soa_equals_the_matrix_form(chain3, chain64):
    """The population's elementwise roll (solvers/objective.py) against roll_error, for
    random angles of the three-axis chain (and the two-axis one), float64."""
    from gimbal_jax.model.geometry import roll_error_soa

    rng = np.random.default_rng(3)
    for chain in (chain3, chain64):
        q = rng.uniform(-1.2, 1.2, (64, chain.n_joints))
        want = np.asarray(jax.vmap(lambda qq: roll_error(chain, qq))(jnp.asarray(q)))
        for fast in (True, False):
            got = jax.jit(lambda x, fast=fast, c=chain: roll_error_soa(
                c, [x[i] for i in range(c.n_joints)], fast_trig=fast))(jnp.asarray(q.T))
            np.testing.assert_allclose(np.asarray(got), want, rtol=1e-12, atol=1e-13)


# ---------------------------------------------------------------------- joint limits

def test_limit_helpers(chain64):
    lo, hi = np.asarray(chain64.limits).T
    inside = jnp.asarray((lo + hi) / 2)
    outside = jnp.asarray([hi[0] + 0.1, lo[1] - 0.2])
    assert bool(within_limits(chain64, inside))
    assert not bool(within_limits(chain64, outside))
    assert bool(within_limits(chain64, outside, tol=0.25))
    np.testing.assert_allclose(clamp_to_limits(chain64, outside), [hi[0], lo[1]])
    np.testing.assert_allclose(limit_margin(chain64, outside), [-0.1, -0.2], atol=1e-15)
    np.testing.assert_allclose(limit_margin(chain64, inside), (hi - lo) / 2, atol=1e-15)


# ------------------------------------------------------------- vmap / jit / compilation

def _small_batch(chain, seed=0):
    rng = np.random.default_rng(seed)
    q = np.stack([q_inside(chain, rng.uniform(0, 1, 2)) for _ in range(N_SMALL)])
    cam, los = jax.vmap(lambda qq: camera_ray(chain, qq))(jnp.asarray(q))
    s = rng.uniform(0.5, 20.0, N_SMALL)
    return q, np.asarray(cam) + s[:, None] * np.asarray(los)


def test_vmap_equals_python_loop(chain64):
    q, targets = _small_batch(chain64)
    qs, T = jnp.asarray(q), jnp.asarray(targets)
    err_v = jax.vmap(lambda a, b: pointing_error(chain64, a, b))(qs + 0.01, T)
    err_l = [pointing_error_j(chain64, qs[i] + 0.01, T[i]) for i in range(N_SMALL)]
    np.testing.assert_allclose(err_v, err_l, rtol=1e-13, atol=1e-16)
    res = solve_batch(get_solver("analytic"), chain64, targets)
    for i in range(N_SMALL):
        qi, si = ik_j(chain64, T[i], jnp.zeros(2))
        np.testing.assert_allclose(res.q[i], qi, rtol=0, atol=1e-13)
        assert int(res.status[i]) == int(si)


def test_jit_equals_no_jit(chain64):
    _, targets = _small_batch(chain64, seed=3)
    for t in targets[:1]:  # eager dispatch is slow: one target
        q_eager, s_eager = analytic_ik(chain64, jnp.asarray(t), jnp.zeros(2))
        q_jit, s_jit = ik_j(chain64, jnp.asarray(t), jnp.zeros(2))
        np.testing.assert_allclose(q_eager, q_jit, rtol=0, atol=1e-13)
        assert int(s_eager) == int(s_jit)
    q = jnp.array([0.4, 0.2])
    np.testing.assert_allclose(forward(chain64, q).rotation, forward_j(chain64, q).rotation,
                               atol=1e-15)


def test_compile_counter_sees_a_new_shape(count_compiles):
    f = jax.jit(lambda x: x * 2.0 + 1.0)
    with count_compiles() as c:
        f(jnp.zeros(13))
    assert c["n"] >= 1
    with count_compiles() as c:
        f(jnp.ones(13))
    assert c["n"] == 0


def test_no_recompilation_on_second_call(chain64, example_gimbal, count_compiles):
    solver = get_solver("analytic")
    q, targets = _small_batch(chain64, seed=5)
    solve_batch(solver, chain64, targets)
    pointing_error_j(chain64, jnp.asarray(q[0]), jnp.asarray(targets[0]))
    other_chain = chain_from_config(example_gimbal, dtype=jnp.float64)  # new arrays
    _, targets2 = _small_batch(chain64, seed=6)
    with count_compiles() as c:
        res = solve_batch(solver, other_chain, targets2, q_prev=q, seed=7)
        res.q.block_until_ready()
        pointing_error_j(other_chain, jnp.asarray(q[1]), jnp.asarray(targets2[1]))
    assert c["n"] == 0


# ---------------------------------------------------------------------------- dtypes

def test_float64_preserved_under_x64(example_gimbal, chain64):
    assert jax.config.jax_enable_x64
    default = chain_from_config(example_gimbal)
    assert all(leaf.dtype == jnp.float64 for leaf in jax.tree_util.tree_leaves(default))
    q = jnp.asarray([0.2, 0.1], jnp.float64)
    pose = forward_j(chain64, q)
    assert all(leaf.dtype == jnp.float64 for leaf in pose)
    assert pointing_error_j(chain64, q, jnp.array([3.0, 1, 0])).dtype == jnp.float64
    assert los_jacobian_j(chain64, q).dtype == jnp.float64
    res = solve_batch(get_solver("analytic"), chain64, np.ones((N_SMALL, 3)))
    assert res.q.dtype == jnp.float64 and res.error.dtype == jnp.float64


def test_float32_chain_stays_float32(chain32):
    assert all(leaf.dtype == jnp.float32 for leaf in jax.tree_util.tree_leaves(chain32))
    q = jnp.asarray([0.2, 0.1], jnp.float32)
    pose = forward_j(chain32, q)
    assert all(leaf.dtype == jnp.float32 for leaf in pose)
    assert pointing_error_j(chain32, q, jnp.array([3.0, 1, 0], jnp.float32)).dtype == \
        jnp.float32
    assert los_jacobian_j(chain32, q).dtype == jnp.float32
    assert rotation_j(chain32.axes[0], q[0]).dtype == jnp.float32
    # the batch solver casts float64 inputs to the chain's dtype
    res = solve_batch(get_solver("analytic"), chain32, np.ones((N_SMALL, 3)),
                      q_prev=np.zeros((N_SMALL, 2)))
    assert res.q.dtype == jnp.float32 and res.error.dtype == jnp.float32


def test_default_dtype_is_float32_without_x64():
    code = textwrap.dedent(f"""
        import jax, jax.numpy as jnp
        assert not jax.config.jax_enable_x64
        from gimbal_jax.config import load_config
        from gimbal_jax.model import chain_from_config, forward, pointing_error
        chain = chain_from_config(load_config({str(CONFIGS / 'two_axis.yaml')!r}).gimbal)
        q = jnp.zeros(2)
        print(chain.origins.dtype, forward(chain, q).los.dtype,
              pointing_error(chain, q, jnp.array([1.0, 0, 0])).dtype)
    """)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=REPO, timeout=120,
                          env={**__import__("os").environ, "JAX_ENABLE_X64": "0",
                               "JAX_PLATFORMS": "cpu"})
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.split() == ["float32", "float32", "float32"]
