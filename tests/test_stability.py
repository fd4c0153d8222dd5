"""Linear stability check of the cascaded controller (gimbal_jax.analysis.stability).

The discrete model is validated piece by piece: the matrix exponential against a
Taylor series and an eigendecomposition, the zero-order-hold discretisation
against a fine RK4 integration, and the closed-loop matrix recursion against a
hand-written loop of the controller's difference equations and against the
code's own ``controller_step``.  Then the two cases of issue 11: the rotor
inertia that is 10× too small (3.8e-8 kg m²) must come out unstable in the gap,
and the data-sheet drive (3.8e-7 kg m², k_t = k_e = 0.016) is evaluated as it is.
"""
from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from gimbal_jax.analysis.stability import (I_P, I_IP, I_IV, I_W, LOAD, N_PLANT, closed_loop,
                                           discretise, expm, joint_plant, loop_modes)

DT = 1e-3
CONFIG = pathlib.Path(__file__).resolve().parent.parent / "configs" / "gimbal" / "two_axis.yaml"
J_LOAD = np.array([1.035e-3, 2.5725e-4])   # diag M(0) of configs/gimbal/two_axis.yaml
GAINS = dict(kp_pos=50.0, ki_pos=50.0, kp_vel=1.0, ki_vel=10.0, k_ff=1.0, k_emf=1.0,
             vel_filter_hz=150.0, omega_max=4.0, v_max=12.0)   # = controller.default_gains


def _params(rotor_inertia, torque_constant, inductance, n=2):
    """Drive-train constants of one motor type per joint (explicit, not read from the
    config, which other work may change)."""
    f = lambda x: np.full(n, float(x))
    return dict(resistance=f(4.09), inductance=f(inductance), torque_constant=f(torque_constant),
                back_emf=f(torque_constant), rotor_inertia=f(rotor_inertia), gear_ratio=f(14.0),
                efficiency=f(0.8), backlash_stiffness=f(30.0), backlash_damping=f(2e-3),
                viscous=f(1e-3), encoder_on_motor=f(1.0))


DATASHEET = _params(3.8e-7, 0.016, 178e-6)
SMALL_ROTOR = _params(3.8e-8, 0.0136, 130e-6)


def _by_mode(rows, joint=0):
    return {r["mode"]: r for r in rows if r["joint"] == joint}


# --------------------------------------------------------------------------- expm

def _taylor(a, terms=120):
    out, term = np.eye(a.shape[0]), np.eye(a.shape[0])
    for k in range(1, terms):
        term = term @ a / k
        out = out + term
    return out


@pytest.mark.parametrize("scale", [1e-3, 0.3, 1.0, 4.0])
def test_expm_matches_taylor_series(scale):
    rng = np.random.default_rng(7)
    for n in (1, 3, 6, 9):
        a = rng.normal(size=(n, n))
        a *= scale / np.max(np.sum(np.abs(a), axis=0))
        ref = _taylor(a)
        assert np.allclose(expm(a), ref, rtol=1e-13, atol=1e-14 * np.max(np.abs(ref)))


def test_expm_stiff_against_eigendecomposition():
    # drivetrain-like spread: a fast electrical pole next to slow mechanics, ‖A‖ ≫ 1
    rng = np.random.default_rng(3)
    d = np.array([-31.0, -2.0 + 0.6j, -2.0 - 0.6j, -0.5, 0.0, 0.2])
    v = rng.normal(size=(6, 6)) + 1j * rng.normal(size=(6, 6))
    # a real matrix with those eigenvalues: conjugate pair columns
    v[:, 2] = np.conj(v[:, 1])
    v[:, [0, 3, 4, 5]] = v[:, [0, 3, 4, 5]].real
    a = (v @ np.diag(d) @ np.linalg.inv(v)).real
    ref = (v @ np.diag(np.exp(d)) @ np.linalg.inv(v)).real
    assert np.allclose(expm(a), ref, rtol=1e-10, atol=1e-10 * np.max(np.abs(ref)))
    # exact special cases (10 squarings here: relative error ~ 2^10 eps)
    assert np.allclose(expm(np.diag([-300.0, 1.0])), np.diag([math.exp(-300.0), math.e]),
                       rtol=1e-12, atol=0)
    w = 5.0
    rot = expm(np.array([[0.0, w], [-w, 0.0]]))
    assert np.allclose(rot, [[math.cos(w), math.sin(w)], [-math.sin(w), math.cos(w)]],
                       atol=1e-13)


# --------------------------------------------------------------------------- plant ZOH

def _rk4(a, b, x0, u, t, steps):
    f = lambda x: a @ x + b[:, 0] * u
    h, x = t / steps, x0.copy()
    for _ in range(steps):
        k1 = f(x)
        k2 = f(x + 0.5 * h * k1)
        k3 = f(x + 0.5 * h * k2)
        k4 = f(x + h * k3)
        x = x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


@pytest.mark.parametrize("mode", ["coupled", "gap"])
def test_zero_order_hold_matches_fine_integration(mode):
    a, b, _ = joint_plant(DATASHEET, 0, J_LOAD[0], mode, gear_loss="reversible")
    ad, bd = discretise(a, b, DT)
    x0 = np.array([0.3, 2.0, -40.0, 0.14, 3.0])   # i, θ, ω, q, q̇
    x1 = _rk4(a, b, x0, 5.0, DT, 2000)
    assert np.allclose(ad @ x0 + bd[:, 0] * 5.0, x1, rtol=1e-9, atol=1e-11)


# --------------------------------------------------------------------------- loop

def _hand_loop(ad, bd, c, g, r, f, steps, gear_ratio, back_emf):
    """The controller's difference equations written out, saturation-free, + plant."""
    alpha = 1.0 - math.exp(-2.0 * math.pi * g["vel_filter_hz"] * DT)
    x = np.zeros(N_PLANT)
    q_prev = w_hat = int_pos = int_vel = 0.0
    out = []
    for _ in range(steps):
        y = c @ x
        w_hat = w_hat + alpha * ((y - q_prev) / DT - w_hat)
        e = r - y
        w_ref = g["kp_pos"] * e + g["ki_pos"] * int_pos + g["k_ff"] * f
        int_pos = int_pos + e * DT
        ev = w_ref - w_hat
        v = g["kp_vel"] * ev + g["ki_vel"] * int_vel + g["k_emf"] * gear_ratio * back_emf * w_ref
        int_vel = int_vel + ev * DT
        q_prev = y
        x = ad @ x + bd[:, 0] * v
        out.append(np.concatenate([x, [q_prev, w_hat, int_pos, int_vel]]))
    return np.array(out)


def _matrix_loop(cl, r, f, steps):
    z, out = np.zeros(cl["phi"].shape[0]), []
    for _ in range(steps):
        z = cl["phi"] @ z + cl["gam"] @ np.array([r, f])
        out.append(z.copy())
    return np.array(out)


@pytest.mark.parametrize("params,mode,steps", [(DATASHEET, "coupled", 400),
                                               (DATASHEET, "gap", 400),
                                               (SMALL_ROTOR, "gap", 120)])
def test_matrix_recursion_matches_difference_equations(params, mode, steps):
    a, b, c = joint_plant(params, 0, J_LOAD[0], mode)
    ad, bd = discretise(a, b, DT)
    cl = closed_loop(ad, bd, c, GAINS, DT, 14.0, params["back_emf"][0])
    r, f = 0.01, 0.2        # position step and a feed-forward rate
    ref = _hand_loop(ad, bd, c, GAINS, r, f, steps, 14.0, params["back_emf"][0])
    got = _matrix_loop(cl, r, f, steps)
    scale = np.max(np.abs(ref), axis=0) + 1e-30
    assert np.all(np.abs(got - ref) <= 1e-9 * scale)


def test_matrix_recursion_matches_controller_step():
    """The same against the code's own controller_step (JAX), saturation out of reach."""
    jnp = pytest.importorskip("jax.numpy")
    from gimbal_jax.sim.controller import Gains, controller_init, controller_step

    params = DATASHEET
    a, b, c = joint_plant(params, 0, J_LOAD[0], "coupled")
    ad, bd = discretise(a, b, DT)
    g = dict(GAINS, omega_max=1e9, v_max=1e9)
    cl = closed_loop(ad, bd, c, g, DT, 14.0, params["back_emf"][0])
    gains = Gains(**{k: jnp.asarray([v], jnp.float64) for k, v in g.items()})
    N, ke = jnp.asarray([14.0]), jnp.asarray([params["back_emf"][0]])
    cs = controller_init(jnp.zeros(1, jnp.float64))
    x = np.zeros(N_PLANT)
    z = np.zeros(cl["phi"].shape[0])
    r, f = 0.01, 0.2
    for _ in range(150):
        v, cs, _ = controller_step(gains, cs, jnp.asarray([c @ x]), jnp.asarray([r]),
                                   jnp.asarray([f]), DT, N, ke)
        x = ad @ x + bd[:, 0] * float(v[0])
        z = cl["phi"] @ z + cl["gam"] @ np.array([r, f])
        np.testing.assert_allclose(z[:N_PLANT], x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(
            z[[I_P, I_W, I_IP, I_IV]],
            np.array([float(cs.q_prev[0]), float(cs.omega_hat[0]), float(cs.int_pos[0]),
                      float(cs.int_vel[0])]), rtol=1e-9, atol=1e-12)


# --------------------------------------------------------------------------- the two cases

def test_small_rotor_inertia_is_unstable_in_the_gap():
    """J_m = 3.8e-8, k_t = 0.0136, kp_vel = 1 V s/rad: k_t kp_vel/(R N J_m) ≈ 6,250 rad/s,
    above the Nyquist limit π/Δt ≈ 3,142 rad/s.  (With the 150 Hz velocity filter and
    the back-EMF pole the measured crossover is lower, ≈ 1.9e3 rad/s, but the phase
    lag there is already past −180°.)"""
    rows = loop_modes(SMALL_ROTOR, GAINS, DT, J_LOAD)
    for j in (0, 1):
        gap = _by_mode(rows, j)["gap"]
        assert not gap["stable"]
        assert gap["spectral_radius"] > 1.05
        assert gap["phase_margin_deg"] < 0 and gap["full_phase_margin_deg"] < 0
        assert gap["gain_margin_db"] < 0 and gap["full_gain_margin_db"] < 0
        assert abs(gap["dominant_eigenvalue"].imag) > 0      # an oscillation, not a drift
        assert gap["crossover_rad_s"] < math.pi / DT


def test_datasheet_drive_is_evaluated():
    """J_m = 3.8e-7, k_t = k_e = 0.016, L = 178 µH, default gains, as they are.
    Measured: stable in both modes (see the module doc of analysis/stability.py and
    the report of issue 11): gap ρ = 0.99898 (the slow pole near the position PI's
    zero −Ki/Kp = −1 rad/s), oscillatory modes |z| ≤ 0.77; velocity loop
    ω_c ≈ 591 rad/s, PM ≈ 51°, GM ≈ 9.7 dB; coupled (joint 0): PM ≈ 35°, GM ≈ 8 dB."""
    rows = loop_modes(DATASHEET, GAINS, DT, J_LOAD)
    assert len(rows) == 4
    for j in (0, 1):
        m = _by_mode(rows, j)
        for mode in ("coupled", "gap"):
            r = m[mode]
            assert r["stable"], (j, mode, r["spectral_radius"])
            assert r["open_loop_unstable_poles"] == 0
            assert r["phase_margin_deg"] > 0 and r["gain_margin_db"] > 0
        assert m["gap"]["phase_margin_deg"] == pytest.approx(51.5, abs=1.0)
        assert m["gap"]["gain_margin_db"] == pytest.approx(9.65, abs=0.2)
        assert m["gap"]["crossover_rad_s"] == pytest.approx(591.0, rel=0.02)
        assert m["gap"]["oscillatory_radius"] < 0.8
        assert m["coupled"]["phase_margin_deg"] > 30 and m["coupled"]["gain_margin_db"] > 7


@pytest.mark.parametrize("params", [DATASHEET, SMALL_ROTOR, _params(3.8e-8, 0.016, 178e-6)])
def test_gap_margins_agree_with_spectral_radius(params):
    """In the gap the full loop has one gain crossover: the sign of its phase margin
    must agree with ρ < 1."""
    for r in loop_modes(params, GAINS, DT, J_LOAD, modes=("gap",)):
        assert len(r["full_gain_crossovers"]) == 1
        assert (r["full_phase_margin_deg"] > 0) == r["stable"]
        assert (r["full_gain_margin_db"] > 0) == r["stable"]


def test_gap_mode_excludes_only_the_coasting_load():
    rows = loop_modes(DATASHEET, GAINS, DT, J_LOAD)
    a, b, c = joint_plant(DATASHEET, 0, J_LOAD[0], "gap")
    ad, bd = discretise(a, b, DT)
    phi = closed_loop(ad, bd, c, GAINS, DT, 14.0, 0.016)["phi"]
    gap = _by_mode(rows)["gap"]
    # the load block is {1 (position), exp(−b Δt/J) (speed)} …
    assert np.allclose(np.sort(gap["decoupled_eigenvalues"].real),
                       [math.exp(-1e-3 * DT / J_LOAD[0]), 1.0], atol=1e-12)
    # … and the full spectrum is exactly the union of the two blocks
    full = np.sort_complex(np.linalg.eigvals(phi))
    union = np.sort_complex(np.concatenate([gap["eigenvalues"], gap["decoupled_eigenvalues"]]))
    assert np.allclose(full, union, atol=1e-8)
    assert len(gap["eigenvalues"]) == 9 - len(LOAD)
    # the coupled mode keeps all nine, none on the unit circle
    cp = _by_mode(rows)["coupled"]
    assert len(cp["eigenvalues"]) == 9 and cp["decoupled_eigenvalues"].size == 0
    assert np.all(np.abs(np.abs(cp["eigenvalues"]) - 1.0) > 1e-4)


def test_api_on_the_config_params_and_default_gains():
    """The documented inputs: plant_model_to_numpy(...) and controller.default_gains."""
    pytest.importorskip("jax")
    from gimbal_jax.config import load_config
    from gimbal_jax.model.plant import plant_model_from_config, plant_model_to_numpy
    from gimbal_jax.twin.plant import params_from_config
    from gimbal_jax.analysis.stability import load_inertia_at
    from gimbal_jax.sim.controller import default_gains

    cfg = load_config(CONFIG)
    params = plant_model_to_numpy(plant_model_from_config(cfg))
    J = load_inertia_at(params_from_config(cfg), np.zeros(2))
    assert J.shape == (2,) and np.all(J > 0)
    rows = loop_modes(params, default_gains(2), DT, J)
    assert [(r["joint"], r["mode"]) for r in rows] == [(0, "coupled"), (0, "gap"),
                                                        (1, "coupled"), (1, "gap")]
    for r in rows:
        for key in ("spectral_radius", "stable", "crossover_rad_s", "gain_margin_db",
                    "phase_margin_deg"):
            assert key in r
        assert np.isfinite(r["spectral_radius"])


def test_shipped_config_is_stable_in_both_drive_modes():
    """configs/gimbal/two_axis.yaml with the default gains: stable coupled and with the
    rotor in the gap (issue 11); the harsh light-rotor variant is not, in the gap."""
    from conftest import CONFIGS
    from gimbal_jax.bench.sim import stability_rows
    from gimbal_jax.config import load_config

    rows = stability_rows(load_config(CONFIGS / "two_axis.yaml"))
    default = [r for r in rows if r["variant"] == "default"]
    assert {r["mode"] for r in default} == {"coupled", "gap"}
    assert all(r["stable"] for r in default), default
    assert all(r["phase_margin_deg"] > 20 for r in default)
    assert not all(r["stable"] for r in rows if r["variant"] == "harsh")
