"""The exact closed-form IK: accuracy on the reference targets, statuses, geometries.

Every batch here has N_SMALL targets (or the 2,000 reference targets), so the
jitted batch solver compiles once per shape and dtype for the whole session.
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from conftest import (CONFIGS, N_SMALL, SHARED_REFERENCE, SHIPPED_REFERENCE,
                      assert_one_line_error, make_gimbal)
from gimbal_jax.config import load_config
from gimbal_jax.model import camera_ray, chain_from_config
from gimbal_jax.solvers import UnsupportedGeometry, check_supported, get_solver, solve_batch
from gimbal_jax.status import Status

SOLVER = get_solver("analytic")


# An independent NumPy forward kinematics (homogeneous transforms,
# docs/conventions.md#kinematic-chain), so accuracy is not judged by the code under test
# alone.

def _rot_np(a, t):
    a = np.asarray(a, np.float64)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + np.sin(t)[..., None, None] * K + \
        (1 - np.cos(t))[..., None, None] * (K @ K)


def fk_numpy(gimbal, q):
    """(camera (N, 3), los (N, 3)) for q (N, n) rad, float64."""
    q = np.asarray(q, np.float64)
    R = np.broadcast_to(np.eye(3), q.shape[:1] + (3, 3))
    p = np.zeros(q.shape[:1] + (3,))
    for i, j in enumerate(gimbal.joints):
        p = p + R @ np.asarray(j.origin)
        R = R @ _rot_np(j.axis, q[:, i])
    return p + R @ np.asarray(gimbal.camera.origin), R @ np.asarray(gimbal.camera.los)


def error_numpy(gimbal, q, targets):
    cam, los = fk_numpy(gimbal, q)
    v = np.asarray(targets, np.float64) - cam
    return np.arctan2(np.linalg.norm(np.cross(los, v), axis=-1), np.sum(los * v, axis=-1))


def reachable_batch(gimbal, seed, margin=0.02):
    """N_SMALL targets T = camera + s·LOS for q drawn inside the limits."""
    rng = np.random.default_rng(seed)
    lim = np.radians([j.limits_deg for j in gimbal.joints])
    q = rng.uniform(lim[:, 0] + margin, lim[:, 1] - margin, (N_SMALL, 2))
    cam, los = fk_numpy(gimbal, q)
    s = np.exp(rng.uniform(np.log(0.5), np.log(20.0), N_SMALL))
    return q, cam + s[:, None] * los


def solve(chain, targets, q_prev=None):
    res = solve_batch(SOLVER, chain, np.asarray(targets, np.float64), q_prev)
    return jax.tree_util.tree_map(np.asarray, res)


def assert_inside_limits(chain, q):
    lim = np.asarray(chain.limits)
    assert np.all(np.isfinite(q))
    assert np.all(q >= lim[:, 0]) and np.all(q <= lim[:, 1])


# ---------------------------------------------------------------------- reference data

def test_shipped_reference_copy_matches_shared():
    if not SHARED_REFERENCE.exists():
        pytest.skip("no ../shared in this checkout (a user's clone)")
    with np.load(SHARED_REFERENCE) as a, np.load(SHIPPED_REFERENCE) as b:
        for key in ("targets", "q_ref"):
            np.testing.assert_array_equal(a[key], b[key])


def test_reference_float64(chain64, example_gimbal, reference):
    res = solve(chain64, reference["targets"])
    assert res.q.shape == (2000, 2) and res.q.dtype == np.float64
    assert np.all(res.status == Status.OK)
    assert res.error.max() <= 1e-9
    assert error_numpy(example_gimbal, res.q, reference["targets"]).max() <= 1e-9
    assert np.abs(res.q - reference["q_ref"]).max() <= 1e-8


def test_reference_float32(chain32, example_gimbal, reference):
    res = solve(chain32, reference["targets"])
    assert res.q.dtype == np.float32
    assert np.all(res.status == Status.OK)
    assert res.error.max() <= 2e-5  # the solver's own float32 evaluation
    # and judged in float64 by the independent FK
    assert error_numpy(example_gimbal, res.q, reference["targets"]).max() <= 2e-5
    assert np.abs(res.q.astype(np.float64) - reference["q_ref"]).max() <= 1e-4


# ---------------------------------------------------------------------------- statuses

def test_small_float32_batch(chain32, example_gimbal):
    q_true, targets = reachable_batch(example_gimbal, seed=11)
    res = solve(chain32, targets, q_prev=q_true)
    assert res.q.dtype == np.float32
    assert np.all(res.status == Status.OK)
    assert error_numpy(example_gimbal, res.q, targets).max() <= 2e-5


def test_outside_limits_is_clamped(chain64, example_gimbal):
    _, targets = reachable_batch(example_gimbal, seed=1)
    targets[0] = [-5.0, 0.0, 0.06]      # straight behind: azimuth 180° > 170°
    targets[1] = [1.0, 0.0, 5.0]        # steeply up: elevation < −45°
    targets[2] = [-3.0, -0.2, 2.0]      # both out
    res = solve(chain64, targets)
    assert list(res.status[:3]) == [Status.CLAMPED] * 3
    assert np.all(res.status[3:] == Status.OK)
    assert_inside_limits(chain64, res.q)
    assert np.all(res.error[:3] > 1e-3)
    lim = np.asarray(chain64.limits)
    assert res.q[1, 1] == pytest.approx(lim[1, 0])          # elevation at its low stop
    assert abs(res.q[0, 0]) == pytest.approx(lim[0, 1])     # azimuth at a stop


def test_inside_offset_circle_is_unreachable():
    gimbal = make_gimbal(o2=(0.03, 0.05, 0.05))             # 5 cm lateral offset
    chain = chain_from_config(gimbal, dtype=jnp.float64)
    _, targets = reachable_batch(gimbal, seed=2)
    targets[0] = [0.02, 0.0, 1.0]       # 2 cm from the azimuth axis < 5 cm offset
    targets[1] = [0.0, 0.03, -2.0]
    targets[2] = [0.0, 0.0, -3.0]       # on the axis itself: no azimuth reaches it
    res = solve(chain, targets)
    assert list(res.status[:3]) == [Status.UNREACHABLE] * 3
    assert np.all(res.status[3:] == Status.OK)
    assert_inside_limits(chain, res.q)
    assert np.all(np.isfinite(res.error))


def test_on_the_azimuth_axis_is_singular_and_keeps_azimuth(chain64, example_gimbal):
    q_true, targets = reachable_batch(example_gimbal, seed=3)
    q_prev = q_true.copy()
    targets[0] = [0.0, 0.0, -4.0]       # straight below the azimuth axis
    q_prev[0] = [0.3, 1.0]
    targets[1] = [0.0, 0.0, 2.5]        # straight above
    q_prev[1] = [-1.1, 0.0]
    res = solve(chain64, targets, q_prev)
    assert list(res.status[:2]) == [Status.SINGULAR] * 2
    assert res.q[0, 0] == pytest.approx(0.3, abs=1e-15)
    assert res.q[1, 0] == pytest.approx(-1.1, abs=1e-15)
    assert_inside_limits(chain64, res.q)
    assert res.q[0, 1] == pytest.approx(math.pi / 2)        # looks down as far as it can
    assert np.all(res.status[2:] == Status.OK)
    np.testing.assert_allclose(res.q[2:], q_true[2:], atol=1e-9)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_targets_are_invalid_and_spoil_nothing(chain64, example_gimbal, bad):
    q_true, targets = reachable_batch(example_gimbal, seed=4)
    clean = solve(chain64, targets, q_true)
    spoiled = targets.copy()
    spoiled[1, 0] = bad
    spoiled[5] = bad
    q_prev = q_true.copy()
    q_prev[5] = [np.nan, 0.2]           # a non-finite warm start too
    res = solve(chain64, spoiled, q_prev)
    assert res.status[1] == Status.INVALID and res.status[5] == Status.INVALID
    assert_inside_limits(chain64, res.q)
    assert np.all(np.isfinite(res.error))
    np.testing.assert_allclose(res.q[1], q_prev[1])           # previous angles kept
    others = [i for i in range(N_SMALL) if i not in (1, 5)]
    np.testing.assert_array_equal(res.q[others], clean.q[others])
    np.testing.assert_array_equal(res.status[others], clean.status[others])
    np.testing.assert_array_equal(res.error[others], clean.error[others])


# -------------------------------------------------------------------------- geometries

GEOMETRIES = {
    "example": make_gimbal(),
    "lateral-offset": make_gimbal(o2=(0.03, 0.05, 0.05)),
    "lateral-camera": make_gimbal(cam=(0.02, -0.03, 0.01)),
    "tilted-elevation": make_gimbal(a2=(0.0, math.cos(0.2), math.sin(0.2))),
    # elevation axis tilted, LOS turned inside the plane ⊥ that axis, all offsets
    "tilted-and-offset": make_gimbal(
        o2=(0.03, 0.04, 0.05), a2=(0.0, math.cos(0.1), math.sin(0.1)),
        cam=(0.02, 0.01, 0.03),
        los=(math.cos(0.2), -math.sin(0.1) * math.sin(0.2), math.cos(0.1) * math.sin(0.2)),
        up=tuple(np.cross([math.cos(0.2), -math.sin(0.1) * math.sin(0.2),
                           math.cos(0.1) * math.sin(0.2)],
                          [0.0, math.cos(0.1), math.sin(0.1)]))),
    "camera-behind-axis": make_gimbal(cam=(-0.04, 0.0, 0.02), lim2=(-60, 60)),
}


@pytest.mark.parametrize("name", list(GEOMETRIES))
@pytest.mark.parametrize("seed", [0, 1])
def test_exact_on_offset_and_tilted_geometries(name, seed):
    gimbal = GEOMETRIES[name]
    chain = chain_from_config(gimbal, dtype=jnp.float64)
    check_supported(chain)
    q_true, targets = reachable_batch(gimbal, seed=100 + seed)
    warm = solve(chain, targets, q_true + 0.01)
    assert np.all(warm.status == Status.OK)
    assert error_numpy(gimbal, warm.q, targets).max() <= 1e-9
    np.testing.assert_allclose(warm.q, q_true, atol=1e-8)
    cold = solve(chain, targets)                 # no warm start: still points exactly
    assert np.all(cold.status == Status.OK)
    assert error_numpy(gimbal, cold.q, targets).max() <= 1e-9
    # the camera-to-target vector lies along the LOS, ahead of the camera
    cam, los = fk_numpy(gimbal, cold.q)
    assert np.all(np.sum((targets - cam) * los, axis=-1) > 0)


def test_nearest_solution_to_previous_is_chosen():
    """With a wide elevation range both azimuth branches are admissible."""
    gimbal = make_gimbal(lim1=(-180, 180), lim2=(-170, 170))
    chain = chain_from_config(gimbal, dtype=jnp.float64)
    q_true, targets = reachable_batch(gimbal, seed=7)
    res = solve(chain, targets, q_true + 0.01)
    np.testing.assert_allclose(res.q, q_true, atol=1e-8)
    assert error_numpy(gimbal, res.q, targets).max() <= 1e-9


# ----------------------------------------------------------------- unsupported chains

def test_los_not_perpendicular_to_elevation_axis_is_unsupported():
    gimbal = make_gimbal(los=(math.cos(0.1), math.sin(0.1), 0.0), up=(0.0, 0.0, 1.0))
    with pytest.raises(UnsupportedGeometry, match="perpendicular"):
        check_supported(chain_from_config(gimbal, dtype=jnp.float64))


def test_parallel_axes_and_three_axes_are_unsupported():
    with pytest.raises(UnsupportedGeometry, match="parallel"):
        check_supported(chain_from_config(make_gimbal(a2=(0, 0, 1)), dtype=jnp.float64))
    three = load_config(CONFIGS / "three_axis.yaml").gimbal
    with pytest.raises(UnsupportedGeometry, match="two-axis"):
        check_supported(chain_from_config(three, dtype=jnp.float64))


def test_cli_reports_unsupported_geometry(tmp_path, run_cli):
    cfg = tmp_path / "skew.yaml"
    cfg.write_text(
        "gimbal:\n  joints:\n"
        "    - {name: azimuth, axis: [0, 0, 1]}\n"
        "    - {name: elevation, axis: [0, 1, 0], origin: [0.03, 0, 0.05]}\n"
        "  camera: {los: [0.8, 0.6, 0.0]}\n")
    targets = tmp_path / "t.npy"
    np.save(targets, np.ones((N_SMALL, 3)))
    rc, out, err = run_cli(["solve", "--config", cfg, "--targets", targets])
    assert_one_line_error(rc, err, "perpendicular", "iterative solver")
    rc, out, err = run_cli(["solve", "--config", CONFIGS / "three_axis.yaml",
                            "--targets", targets])
    assert_one_line_error(rc, err, "two-axis", "3 joints")


def test_reachable_batch_helper_is_consistent(chain64, example_gimbal):
    """The NumPy FK used above agrees with the library's."""
    q, _ = reachable_batch(example_gimbal, seed=9)
    cam, los = fk_numpy(example_gimbal, q)
    cam_j, los_j = jax.vmap(lambda qq: camera_ray(chain64, qq))(jnp.asarray(q))
    np.testing.assert_allclose(cam, cam_j, atol=1e-15)
    np.testing.assert_allclose(los, los_j, atol=1e-15)
