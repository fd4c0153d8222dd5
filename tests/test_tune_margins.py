"""Margins in ``gimbal-jax tune`` (issue 28 item 5): the open loop at the motor voltage,
the disk margin and its guarantee, the derivative-free baselines, the spec's checks."""
from __future__ import annotations

import math
import os

import numpy as np
import pytest

STAB_CFG = os.path.join(os.path.dirname(__file__), "..", "configs", "gimbal",
                        "two_axis_stabilised.yaml")


@pytest.fixture(scope="module")
def loop():
    """(gains of joint 0, its nominal JointPlant, gyro α, dt, gyro delay, observer)."""
    import jax
    import jax.numpy as jnp

    from gimbal_jax.config import load_config
    from gimbal_jax.model.plant import plant_model_from_config
    from gimbal_jax.sim.controller import controller_from_config
    from gimbal_jax.tune import design, linear
    cfg = load_config(STAB_CFG)
    plant = plant_model_from_config(cfg)
    dt = 1.0 / cfg.hardware.control_rate_hz
    ctl = controller_from_config(cfg, plant, dt)
    params, J, alpha, _ = design.control_figures(cfg, plant, dt, 1)
    p = linear.plant_samples(params, dt, J, 0.0)[0][0]
    g = jax.tree.map(lambda x: jnp.asarray(x, jnp.float32)[0], ctl.gains)
    obs = bool(np.any(np.asarray(ctl.gains.dob_hz) > 0))
    return g, p, alpha, dt, design.gyro_delay_samples(cfg, dt), obs


def test_closing_the_open_loop_gives_the_closed_loop(loop):
    """v_a = v_c closes the loop broken at the motor voltage: A + B C (D = 0) is exactly
    the closed loop's Φ, for each delay on the voltage and on the gyro."""
    from gimbal_jax.tune import linear
    g, p, alpha, dt, _, _ = loop
    for delay, gd in ((0, 0), (1, 1), (2, 0)):
        a, b, c, d = (np.asarray(x, np.float64) for x in linear.open_loop(g, p, alpha, dt,
                                                                          delay, gd))
        phi = np.asarray(linear.matrices(g, p, alpha, dt, delay, gd)[0], np.float64)
        assert float(d) == 0.0
        np.testing.assert_allclose(a + np.outer(b, c), phi, rtol=1e-5, atol=1e-6)


def test_disk_margin_guarantees_the_classical_margins(loop):
    """The symmetric disk margin α bounds both classical margins from below (Seiler et
    al. 2020): GM ≥ 20 log10((2 + α)/(2 − α)), PM ≥ 2 atan(α/2) — on the shipped loop and
    with one more period of gyro delay (less margin)."""
    from gimbal_jax.tune import linear
    g, p, alpha, dt, gd, obs = loop
    seen = []
    for extra in (0, 1):
        m = linear.classical_margins(g, p, alpha, dt, 1, gd + extra, obs, n_freq=3000)
        a = m["disk_margin"]
        assert 0 < a < 2
        assert m["gain_margin_db"] >= 20 * math.log10((2 + a) / (2 - a)) - 1e-6
        assert m["phase_margin_deg"] >= math.degrees(2 * math.atan(a / 2)) - 1e-6
        seen.append(m)
    # the extra sample of gyro delay costs phase at the crossover (ω_c Δt ≈ 2π f_c Δt)
    fc = seen[0]["gain_crossover_hz"]
    lost = seen[0]["phase_margin_deg"] - seen[1]["phase_margin_deg"]
    assert lost == pytest.approx(360 * fc * dt, rel=0.35)
    assert linear.disk_required(6.0, 40.0) == pytest.approx(2 * math.tan(math.radians(20)))


def _quadratic_problem(target):
    import jax.numpy as jnp

    from gimbal_jax.tune.design import Problem
    calls = []

    def loss(theta):
        calls.append(1)
        v = jnp.sum((theta["a"] - jnp.asarray(target)) ** 2)
        return (v, {}), None
    z = np.zeros(3)
    return Problem(("a",), {"a": z}, {"a": z - 5}, {"a": z + 5}, None, loss, ()), calls


def test_nelder_mead_spends_its_budget_and_finds_a_quadratic_minimum():
    from gimbal_jax.tune import baselines
    target = np.array([1.0, -2.0, 0.5])
    prob, calls = _quadratic_problem(target)
    theta, best, losses = baselines.nelder_mead(prob, 150)
    assert len(losses) == len(calls) == 150
    assert best == min(losses) < 1e-3
    np.testing.assert_allclose(np.asarray(theta["a"]), target, atol=0.05)
    prob, calls = _quadratic_problem(target)
    _, rs_best, rs = baselines.random_search(prob, 150, seed=0)
    assert len(rs) == 150 and rs_best > best    # the simplex beats blind draws here


def test_validation_base_profiles_are_checked(tmp_path):
    from gimbal_jax.config.schema import ConfigError
    from gimbal_jax.tune.spec import load_tune_spec
    p = tmp_path / "s.yaml"
    p.write_text(f"base_config: {os.path.abspath(STAB_CFG)}\n"
                 "validation: {base_profiles: [none, submarine]}\n")
    with pytest.raises(ConfigError, match=r"validation\.base_profiles\[1\].*submarine"):
        load_tune_spec(str(p))
    p.write_text(f"base_config: {os.path.abspath(STAB_CFG)}\n"
                 "validation: {base_profiles: [none, ship]}\n"
                 "objective: {phase_margin_deg: 95}\n")
    with pytest.raises(ConfigError, match=r"objective\.phase_margin_deg"):
        load_tune_spec(str(p))


def test_stabilised_config_ships_the_tuned_gains():
    """One truth: the gains two_axis_stabilised.yaml ships are the ones `gimbal-jax tune
    sweeps/tune_stabilised.yaml --out reports/tune` chose under the margin constraints
    (reports/tune/tuned.yaml), to the 6 significant digits tuned.yaml writes."""
    from gimbal_jax.config import load_config
    from gimbal_jax.tune.spec import load_tune_spec
    root = os.path.join(os.path.dirname(__file__), "..")
    spec, _ = load_tune_spec(os.path.join(root, "sweeps", "tune_stabilised.yaml"))
    shipped = load_config(STAB_CFG).controller.gains
    tuned = load_config(os.path.join(root, "reports", "tune", "tuned.yaml")).controller.gains
    for k in spec.parameters:
        assert getattr(shipped, k) == getattr(tuned, k), k
