"""The plant (model/plant.py): the issue's "Must show" list, plus config errors.

Compiled functions are shared: one float32 8 s rollout (8000 control steps of
the default 10 sub-steps) serves every single-run physics test — constants
are arrays, so a changed constant is not a recompile; ``dt`` is an argument,
so the fast motor tests reuse it with a tiny ``dt``.
"""
from __future__ import annotations

import copy
import dataclasses
import math
import pathlib

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gimbal_jax.components.base_motion import sinusoid
from gimbal_jax.components.plant_arrays import base_fields
from gimbal_jax.config import Config, ConfigError, load_config, parse, read_yaml
from gimbal_jax.model.encoders import encoder_reading
from gimbal_jax.model.plant import (plant_energy, plant_init, plant_model_from_config,
                                    plant_model_to_numpy, plant_rollout, plant_step_info)
from gimbal_jax.twin import plant as np_plant

CONFIGS = pathlib.Path(__file__).resolve().parent.parent / "configs" / "gimbal"
F32 = jnp.float32
T_STEPS = 8000          # 8 s at 1 kHz (paper protocol)
DT = 1e-3               # s, control period
CFG = load_config(CONFIGS / "two_axis.yaml")
M32 = plant_model_from_config(CFG, dtype=F32)
Z2 = np.zeros(2)

ROLLOUT = jax.jit(plant_rollout)
ENERGY = jax.jit(jax.vmap(plant_energy, in_axes=(None, 0)))
STEP = jax.jit(plant_step_info)
VSTEP = jax.jit(jax.vmap(plant_step_info, in_axes=(0, 0, 0, 0, None)))
ENCODER = jax.jit(encoder_reading)


def _need_x64():
    if not jax.config.jax_enable_x64:
        pytest.skip("needs float64 (jax_enable_x64)")


def _run(model, state, volts, dist, dt=DT):
    dtype = state.q.dtype
    return ROLLOUT(model, state, jnp.asarray(volts, dtype), jnp.asarray(dist, dtype),
                   jnp.asarray(dt, dtype))


def _zeros(steps=T_STEPS, n=2):
    return np.zeros((steps, n))


def _lossless(m):
    """No friction, no gear/contact loss, motor terminals open (k_t = k_e = 0:
    no current can flow, so the windings neither drive nor brake)."""
    z = jnp.zeros(m.n_joints)
    return m.replace(torque_constant=z, back_emf=z, viscous=z, coulomb=z, stribeck=z,
                     motor_coulomb=z, backlash_damping=z, efficiency=jnp.ones(m.n_joints))


def _test_inputs(steps=T_STEPS, seed=0):
    """Sinusoidal voltages on both axes + the paper's S1 disturbance in [1, 5] s."""
    t = np.arange(steps) * DT
    volts = np.stack([4.0 * np.sin(2 * np.pi * 0.7 * t), 3.0 * np.sin(2 * np.pi * 0.4 * t)], 1)
    on = (t >= 1.0) & (t < 5.0)
    dist = np.stack([0.05 * np.sin(2 * np.pi * 0.5 * t) * on] * 2, 1)
    return volts, dist


# --------------------------------------------------------------------------- energy

@pytest.mark.parametrize("rigid_every", [None, 1], ids=["default", "exact"])
def test_energy_conserved_without_input_friction_or_disturbance(rigid_every):
    """Lossless plant, free motion for 8 s (pendulum elevation, Coriolis coupling,
    free motors rattling through the backlash): |E(t) − E(0)| ≤ 1e-3 of the
    energy exchanged (kinetic + potential swing).  Measured (float32) 4.4e-4 with
    the default linearised rigid terms (once per period), 4.0e-4 exact."""
    m = _lossless(M32)
    if rigid_every is not None:
        m = dataclasses.replace(m, rigid_every=rigid_every)
    s0 = plant_init(m, [0.2, 0.3], [1.0, -1.5])
    _, states, info = _run(m, s0, _zeros(), _zeros())
    E = np.asarray(ENERGY(m, states), np.float64)
    E0 = float(plant_energy(m, s0))
    assert np.all(np.isfinite(E))
    assert np.count_nonzero(np.asarray(info.tau_drive)) > 100  # contacts happened
    # energy scale: initial kinetic energy + the potential swing along the run
    rest = lambda st: st._replace(qd=st.qd * 0.0, omega=st.omega * 0.0)
    pot = np.asarray(ENERGY(m, rest(states)), np.float64)
    scale = (E0 - float(plant_energy(m, rest(s0)))) + float(np.ptp(pot))
    assert scale > 1e-3
    assert np.max(np.abs(E - E0)) <= 1e-3 * scale, (np.max(np.abs(E - E0)), scale)


def test_energy_only_decreases_with_friction():
    """Same free motion with the configured friction and contact damping: E(t) is
    non-increasing at every 1 ms sample (float32 round-off 1e-7 J allowed)."""
    z = jnp.zeros(2)
    m = M32.replace(torque_constant=z, back_emf=z)
    s0 = plant_init(m, [0.2, 0.3], [1.0, -1.5])
    _, states, _ = _run(m, s0, _zeros(), _zeros())
    E = np.concatenate([[float(plant_energy(m, s0))], np.asarray(ENERGY(m, states))])
    assert np.max(np.diff(E)) <= 1e-7
    assert E[-1] < E[0] - 1e-3  # and it really dissipates


def test_base_rate_couples_into_free_azimuth():
    """Base yaw rate ω_bz = A sin(2πft) under a frictionless gimbal with its gears
    disengaged (contact stiffness 0) and no gravity: the links' inertial angular
    momentum about z stays 0, so the azimuth joint counter-rotates,
    q_az(t) = −A(1 − cos 2πft)/(2πf), and the elevation stays put.  (Engaged,
    the rotor drags: q̇ = −ω_b·I_L/(I_L + N²J_m), 0.7 % less.)"""
    m = _lossless(M32).replace(gravity=jnp.zeros(3), backlash_stiffness=jnp.zeros(2),
                               **base_fields(sinusoid([0.0, 0.0, math.radians(20.0)],
                                                      [1.0, 1.0, 0.5])))
    _, states, _ = _run(m, plant_init(m), _zeros(), _zeros())
    A, w = math.radians(20.0), 2 * math.pi * 0.5
    t = np.arange(1, T_STEPS + 1) * DT
    expected = -A * (1.0 - np.cos(w * t)) / w
    q = np.asarray(states.q, np.float64)
    assert np.max(np.abs(q[:, 0] - expected)) < 1e-3 * A / w
    assert np.max(np.abs(q[:, 1])) < 1e-5
    R = np.asarray(states.base_rotation[-1], np.float64)
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-5)


def test_base_acceleration_acts_as_gravity_through_the_mass_imbalance():
    """Equivalence principle: a base accelerating upward at 9.81 m/s² with gravity off
    moves the gimbal (its payload's CG off the axes) exactly as gravity does on a fixed
    base: the linear acceleration enters as R_bᵀ g − a_b (model/plant.base_gravity);
    and a sideways acceleration does move it (the imbalance is felt)."""
    arr = sinusoid([0.0, 0.0, 0.0], [1.0, 1.0, 1.0])
    up = arr._replace(accel_amp=arr.accel_amp.copy(), accel_freq=np.zeros((3, 32)),
                      accel_phase=np.full((3, 32), math.pi / 2))
    up.accel_amp[2, 0] = 9.81
    grav = M32.replace(gravity=jnp.asarray([0.0, 0.0, -9.81]))
    acc = M32.replace(gravity=jnp.zeros(3), **base_fields(up))
    s0 = plant_init(grav, jnp.asarray([0.3, 0.4]))
    volts = _zeros(200)
    _, a, _ = _run(grav, s0, volts, volts)
    _, b, _ = _run(acc, s0, volts, volts)
    np.testing.assert_allclose(np.asarray(b.q), np.asarray(a.q), rtol=1e-5, atol=1e-7)
    assert np.ptp(np.asarray(a.q)[:, 1]) > 1e-3        # gravity really moves it
    side = up._replace(accel_amp=np.zeros((3, 32)))
    side.accel_amp[0, 0] = 9.81
    _, c, _ = _run(acc.replace(**base_fields(side)), s0, volts, volts)
    assert np.max(np.abs(np.asarray(c.q) - np.asarray(a.q))) > 1e-3


# --------------------------------------------------------------------------- motor

def _motor_step_response():
    """12 V step on a motor with its gearhead output free (contact stiffness 0)."""
    z = jnp.zeros(2)
    m = M32.replace(backlash_stiffness=z, backlash_damping=z)
    R, _, kt, ke, J, _ = _motor_constants()
    dt = 24.0 * R * J / (kt * ke) / T_STEPS  # 8000 steps = 24 τ_m (τ_m ≈ 6.1 ms: 18 µs)
    volts = np.full((T_STEPS, 2), 12.0)
    _, states, info = _run(m, plant_init(m), volts, _zeros(), dt)
    return m, dt, np.asarray(states.omega[:, 0], np.float64), info


def _motor_constants():
    mot = CFG.hardware.motor
    return (mot.resistance_ohm, mot.inductance_H, mot.torque_constant_Nm_per_A,
            mot.back_emf_V_s_per_rad, mot.rotor_inertia_kg_m2, mot.no_load_current_A)


def test_voltage_step_no_load_speed():
    """ω_∞ = (V − R I_0)/k_e (steady state: k_t i = k_t I_0, V = R I_0 + k_e ω);
    2232U012S: (12 − 4.09·0.018)/0.016 ≈ 745.4 rad/s ≈ 7118 rpm.  Tol 0.1 %."""
    R, L, kt, ke, J, I0 = _motor_constants()
    _, _, omega, _ = _motor_step_response()
    w_inf = (12.0 - R * I0) / ke
    assert omega[-1] == pytest.approx(w_inf, rel=1e-3)


def test_voltage_step_mechanical_time_constant():
    """L di/dt = V − R i − k_e ω, J ω̇ = k_t (i − I_0): poles of L J s² + R J s + k_t k_e,
    ω/ω_∞ = 1 − (s₂e^{s₁t} − s₁e^{s₂t})/(s₂ − s₁).  The 63.2 % time matches that
    solution within 1 % and the data-sheet τ_m = R J/(k_t k_e) ≈ 6.1 ms within 5 %
    (τ_m is the sum of the two pole time constants)."""
    R, L, kt, ke, J, I0 = _motor_constants()
    _, dt, omega, _ = _motor_step_response()
    w_inf = (12.0 - R * I0) / ke
    disc = math.sqrt((R * J) ** 2 - 4 * L * J * kt * ke)
    s1, s2 = (-R * J + disc) / (2 * L * J), (-R * J - disc) / (2 * L * J)
    t = np.arange(1, T_STEPS + 1) * dt
    model = 1.0 - (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s2 - s1)

    def t63(y):
        k = int(np.argmax(y >= 1.0 - math.exp(-1.0)))
        y0, y1 = y[k - 1], y[k]
        return t[k - 1] + (1.0 - math.exp(-1.0) - y0) / (y1 - y0) * dt

    tau_m = R * J / (kt * ke)
    measured = t63(omega / w_inf)
    assert measured == pytest.approx(t63(model), rel=0.01)
    assert measured == pytest.approx(tau_m, rel=0.05)


def test_voltage_saturation_and_current_limit_flags():
    """Commands beyond ±12 V are clipped and flagged; a low current limit acts."""
    m = M32.replace(current_limit=jnp.full(2, 0.5))
    s = plant_init(m)
    s1, info = STEP(m, s, jnp.asarray([20.0, -3.0], F32), jnp.zeros(2, F32), jnp.asarray(DT, F32))
    np.testing.assert_array_equal(np.asarray(info.voltage), [12.0, -3.0])
    np.testing.assert_array_equal(np.asarray(info.voltage_saturated), [True, False])
    np.testing.assert_array_equal(np.asarray(info.current_limited), [True, True])
    assert np.all(np.abs(np.asarray(s1.current)) <= 0.5 + 1e-6)


# --------------------------------------------------------------------------- backlash

def test_backlash_load_still_until_contact():
    """Frictionless load, no gravity, slow motor: the load does not move at all
    while the motor crosses the free half-play b/2, then contact drives it."""
    z = jnp.zeros(2)
    m = M32.replace(viscous=z, coulomb=z, gravity=jnp.zeros(3))
    volts = np.full((T_STEPS, 2), 0.1)  # ω_m ≈ (0.1 − R I_0)/k_e ≈ 1.65 rad/s
    _, states, info = _run(m, plant_init(m), volts, _zeros())
    tau = np.asarray(info.tau_drive[:, 0])
    q = np.asarray(states.q[:, 0], np.float64)
    wind = np.asarray(states.theta[:, 0] / m.gear_ratio[0], np.float64)
    k = int(np.argmax(tau != 0.0))
    b = math.radians(CFG.hardware.gearhead.backlash_deg)
    assert k > 10
    assert np.all(q[:k] == 0.0)            # load perfectly still in the gap
    step = wind[k] - wind[k - 1]
    assert wind[k - 1] <= 0.5 * b + 1e-7 and wind[k] >= 0.5 * b - step - 1e-7
    assert q[-1] > 1e-3                    # after contact the load moves


def test_backlash_dead_band_width():
    """Load held by its Coulomb friction, no gravity: the motor (geared down)
    travels between the two tooth flanks; contact begins on each side in the
    period where the wind-up crosses ±b/2."""
    m = M32.replace(gravity=jnp.zeros(3))
    t = np.arange(T_STEPS) * DT
    v = np.where(t < 1.0, 0.1, -0.1)  # above the motor's breakaway R I_0 = 0.074 V
    volts = np.stack([v, v], 1)
    _, states, info = _run(m, plant_init(m), volts, _zeros())
    tau = np.asarray(info.tau_drive[:, 0])
    wind = np.asarray(states.theta[:, 0] / m.gear_ratio[0] - states.q[:, 0], np.float64)
    q = np.asarray(states.q[:, 0])
    k_pos = int(np.argmax(tau > 0))
    k_neg = int(np.argmax(tau < 0))
    b = math.radians(CFG.hardware.gearhead.backlash_deg)
    assert 0 < k_pos < 1000 < k_neg
    # the load stays put but for the rotor's impacts on the flanks: N²J_m = 7.4e-5 kg m²
    # hitting at 0.12 rad/s kicks the 1e-3 kg m² load to ~0.02 rad/s, which its 4 mN m
    # of friction stops within ~4e-5 rad (measured 6.8e-5): far less than the play
    assert np.max(np.abs(q)) < 1e-2 * b
    # contact begins where the wind-up crosses ±b/2: the flanks are b apart
    assert wind[k_pos - 1] <= 0.5 * b <= wind[k_pos]
    assert wind[k_neg] <= -0.5 * b <= wind[k_neg - 1]
    # in contact until the reversal at step 1000; the rotor (τ_m ≈ 6 ms) keeps the mesh
    # loaded for a few more periods, then it crosses the gap free
    assert np.all(tau[k_pos:1000] > 0) and np.all(tau[1010:k_neg] == 0)


# --------------------------------------------------------------------------- integration

def test_halving_the_step_changes_8s_trajectory_little():
    """Default 10 sub-steps (h = 0.1 ms) vs 20: max |Δq| over 8 s below 3e-3 rad
    (0.17°) on sinusoidal drive + S1 disturbance.  The scheme is first order
    (measured 10→20→40: 1.0e-3, 4.5e-4, 2.2e-4 rad over 2.5 s in float64)."""
    volts, dist = _test_inputs()
    s0 = plant_init(M32)
    _, st10, _ = _run(M32, s0, volts, dist)
    _, st20, _ = _run(dataclasses.replace(M32, substeps=20), s0, volts, dist)
    dq = np.abs(np.asarray(st10.q, np.float64) - np.asarray(st20.q, np.float64)).max()
    assert np.ptp(np.asarray(st10.q[:, 0])) > 0.5  # the trajectory actually moves
    assert dq < 3e-3, dq


def _stiffest_backlash():
    """The stiffest mesh among the configs with a free play (a direct drive's hub, as in
    two_axis_stabilised.yaml, has none and its own sub-step: bench sim's contract)."""
    ks = []
    for path in sorted(CONFIGS.glob("*.yaml")):
        cfg = load_config(path)
        if cfg.plant.bodies is not None and cfg.hardware.gearhead.backlash_deg > 0:
            ks.append(cfg.plant.backlash.stiffness_Nm_per_rad)
    return max(ks)


def test_default_step_stable_for_stiffest_configured_backlash():
    """±12 V square wave reversing every 0.2 s (repeated impacts through the gap)
    with the stiffest backlash of configs/gimbal/*.yaml: bounded, and h·ω_n < 1
    for the contact mode ω_n² = k (1/(N² J_m) + 1/M_ii) (symplectic Euler
    needs < 2)."""
    k = _stiffest_backlash()
    m = M32.replace(backlash_stiffness=jnp.full(2, k))
    h = DT / m.substeps
    N, Jm = float(m.gear_ratio[0]), float(m.rotor_inertia[0])
    wn = math.sqrt(k * (1.0 / (N * N * Jm) + 1.0 / 1e-4))  # M_ii ≥ 1e-4 kg m^2 here
    assert h * wn < 1.0
    t = np.arange(T_STEPS) * DT
    v = 12.0 * np.sign(np.sin(2 * np.pi * t / 0.4) + 1e-9)
    _, states, info = _run(m, plant_init(m), np.stack([v, v], 1), _zeros())
    om = np.asarray(states.omega)
    assert np.all(np.isfinite(om)) and np.all(np.isfinite(np.asarray(states.q)))
    R, L, kt, ke, J, I0 = _motor_constants()
    assert np.abs(om).max() < 1.05 * 12.0 / ke  # never faster than no-load speed
    assert np.count_nonzero(np.diff(np.sign(np.asarray(info.tau_drive[:, 1])))) > 20


# --------------------------------------------------------------------------- twin, vmap, jit

@pytest.mark.slow
def test_numpy_twin_agrees_over_8s():
    """Same inputs (sinusoids, S2 random ±0.08 N m every step, S3 step), float64,
    2 sub-steps (to keep the NumPy run short): states agree to 1e-9 over 8 s."""
    _need_x64()
    m = dataclasses.replace(plant_model_from_config(CFG, dtype=jnp.float64), substeps=2)
    p = plant_model_to_numpy(m)
    volts, dist = _test_inputs()
    t = np.arange(T_STEPS) * DT
    rng = np.random.default_rng(7)
    dist = dist + rng.uniform(-0.08, 0.08, dist.shape) * ((t >= 1) & (t < 5))[:, None]
    dist[(t >= 2.0) & (t < 2.1)] += 0.10
    s0 = plant_init(m, [0.1, -0.2])
    _, states, info = _run(m, s0, volts, dist)
    s = np_plant.init(p, [0.1, -0.2])
    worst = 0.0
    for k in range(T_STEPS):
        s, inf = np_plant.step_info(p, s, volts[k], dist[k], DT)
        if k % 97 == 0 or k == T_STEPS - 1:
            for name in ("q", "qd", "theta", "omega", "current"):
                a, b = getattr(s, name), np.asarray(getattr(states, name)[k])
                worst = max(worst, float(np.max(np.abs(a - b))))
            np.testing.assert_allclose(inf.tau_drive, np.asarray(info.tau_drive[k]),
                                       atol=1e-9)
            np.testing.assert_allclose(inf.elec_energy_J, np.asarray(info.elec_energy_J[k]),
                                       atol=1e-12)
    assert worst < 1e-9, worst
    last = jax.tree.map(lambda x: x[-1], states)
    assert np_plant.plant_energy(p, s) == pytest.approx(float(plant_energy(m, last)), abs=1e-12)
    counts, angle = np_plant.encoder_reading(p, s)
    reading = encoder_reading(m, last)
    np.testing.assert_array_equal(counts, np.asarray(reading.counts))


def test_twin_params_from_config_match_export():
    p1 = np_plant.params_from_config(CFG)
    p2 = plant_model_to_numpy(plant_model_from_config(CFG, dtype=F32))
    assert set(p1) == set(p2)
    for k in p1:
        np.testing.assert_allclose(p1[k], p2[k], rtol=1e-6, err_msg=k)


def _variants(n_batch=4):
    """A batch of plant variants: different motors, backlash, friction, inertia."""
    scale = jnp.linspace(0.8, 1.25, n_batch, dtype=F32)
    models = [M32.replace(resistance=M32.resistance * s, backlash_width=M32.backlash_width * s,
                          coulomb=M32.coulomb * s,
                          bodies=M32.bodies._replace(mass=M32.bodies.mass * s))
              for s in scale]
    return models


def test_vmap_over_plant_variants_equals_loop():
    models = _variants()
    batch = jax.tree.map(lambda *xs: jnp.stack(xs), *models)
    s0 = plant_init(M32, [0.1, 0.2], [0.5, -0.3])
    states = jax.tree.map(lambda x: jnp.stack([x] * len(models)), s0)
    u = jnp.asarray([[2.0, -1.0], [5.0, 3.0], [-12.0, 0.5], [0.0, 8.0]], F32)
    d = jnp.full((len(models), 2), 0.03, F32)
    dt = jnp.asarray(DT, F32)
    loop = [s0] * len(models)
    for _ in range(5):
        states, infos = VSTEP(batch, states, u, d, dt)
        outs = [STEP(mi, si, u[i], d[i], dt) for i, (mi, si) in enumerate(zip(models, loop))]
        loop = [o[0] for o in outs]
    for i, (si, ii) in enumerate(outs):
        for a, b in zip(jax.tree.leaves(si), jax.tree.leaves(jax.tree.map(lambda x: x[i], states))):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-5, atol=1e-7)
        for a, b in zip(jax.tree.leaves(ii), jax.tree.leaves(jax.tree.map(lambda x: x[i], infos))):
            np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=2e-5, atol=1e-7)


@pytest.mark.slow
def test_jit_equals_no_jit():
    m = dataclasses.replace(M32, substeps=1)  # eager autodiff is slow: one sub-step
    s0 = plant_init(m, [0.1, 0.2], [0.5, -0.3])
    u, d = jnp.asarray([2.0, -1.0], F32), jnp.asarray([0.01, 0.0], F32)
    dt = jnp.asarray(DT, F32)
    s_jit, i_jit = STEP(m, s0, u, d, dt)
    with jax.disable_jit():
        s_eager, i_eager = plant_step_info(m, s0, u, d, dt)
    for a, b in zip(jax.tree.leaves((s_jit, i_jit)), jax.tree.leaves((s_eager, i_eager))):
        np.testing.assert_allclose(np.asarray(a), np.asarray(b), rtol=1e-5, atol=1e-7)


def test_float64_preserved():
    _need_x64()
    m = plant_model_from_config(CFG, dtype=jnp.float64)
    s = plant_init(m)
    assert all(x.dtype == jnp.float64 for x in jax.tree.leaves(m))
    assert all(x.dtype == jnp.float64 for x in jax.tree.leaves(s))
    assert all(x.dtype == jnp.float32 for x in jax.tree.leaves(M32))


# --------------------------------------------------------------------------- encoders

def test_encoder_quantisation_motor_and_load_side():
    """4096 CPR × 4 = 16384 counts per shaft revolution, floor counts, the angle
    reconstructed at mid-count; on the motor side one count is 2π/(16384·14) rad at
    the load."""
    s = plant_init(M32)._replace(q=jnp.asarray([0.30, -0.20], F32),
                                 theta=jnp.asarray([0.30 * 14 + 1e-3, -0.20 * 14], F32))
    r = ENCODER(M32, s, None)
    cpr = 16384
    counts = np.floor(np.array([4.201, -2.8]) * cpr / (2 * np.pi))
    np.testing.assert_array_equal(np.asarray(r.counts), counts)
    lsb = 2 * np.pi / (cpr * 14)
    np.testing.assert_allclose(np.asarray(r.angle), (counts + 0.5) * lsb, rtol=1e-6)
    assert np.all(np.abs(np.asarray(r.angle) - np.array([0.30 + 1e-3 / 14, -0.20]))
                  <= 0.5 * lsb * (1 + 1e-4))
    load = M32.replace(encoder_on_motor=jnp.zeros(2))
    r2 = ENCODER(load, s, None)
    np.testing.assert_array_equal(np.asarray(r2.counts),
                                  np.floor(np.array([0.30, -0.20]) * cpr / (2 * np.pi)))
    noisy = M32.replace(encoder_noise_counts=jnp.full(2, 50.0))
    r3 = ENCODER(noisy, s, jnp.asarray([1.0, -2.0], F32))
    np.testing.assert_array_equal(np.asarray(r3.counts) - np.asarray(r.counts),
                                  np.floor(np.array([4.201, -2.8]) * cpr / (2 * np.pi)
                                           + np.array([50.0, -100.0])) - counts)


# --------------------------------------------------------------------------- config

BASE = read_yaml(CONFIGS / "two_axis.yaml")


def _with(path, value):
    data = copy.deepcopy(BASE)
    node = data
    keys = path.split(".")
    for key in keys[:-1]:
        if "[" in key:
            name, idx = key[:-1].split("[")
            node = node[name][int(idx)]
        else:
            node = node.setdefault(key, {})
    if value is _DELETE:
        node.pop(keys[-1])
    else:
        node[keys[-1]] = value
    return data


_DELETE = object()
_BODY = {"mass_kg": 0.1, "com_m": [0, 0, 0], "inertia_kg_m2": [1e-4, 1e-4, 1e-4, 0, 0, 0]}

BAD = [
    ("plant.bodies[0].mass_kg", -0.2, "plant.bodies[0].mass_kg"),
    ("plant.bodies[0].mass_kg", 0.0, "plant.bodies[0].mass_kg"),
    ("plant.bodies[1].com_m", [0.0, 0.0], "plant.bodies[1].com_m"),
    ("plant.bodies[0].inertia_kg_m2", [-1e-4, 1e-4, 1e-4, 0, 0, 0],
     "plant.bodies[0].inertia_kg_m2"),
    ("plant.bodies[0].inertia_kg_m2", [1e-4, 1e-4, 1e-4, 2e-4, 0, 0],   # not positive-definite
     "plant.bodies[0].inertia_kg_m2"),
    ("plant.bodies[1].inertia_kg_m2", [1e-4, 1e-4, 5e-4, 0, 0, 0],      # I1 + I2 < I3
     "plant.bodies[1].inertia_kg_m2"),
    ("plant.bodies[0].inertia_kg_m2", [1e-4, 1e-4, 1e-4, 0, 0], "plant.bodies[0].inertia_kg_m2"),
    ("plant.bodies[0].inertia_kg_m2", _DELETE, "plant.bodies[0].inertia_kg_m2"),
    ("plant.bodies[0].inertia_matrix_kg_m2", [[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, 1e-4]],
     "plant.bodies[0].inertia_matrix_kg_m2"),                          # both forms given
    ("plant.bodies", [_BODY, _BODY, _BODY], "plant.bodies"),           # 3 bodies, 2 joints
    ("plant.bodies", [], "plant.bodies"),
    ("plant.friction.coulomb_Nm", -1e-3, "plant.friction.coulomb_Nm"),
    ("plant.friction.viscous_Nm_s_per_rad", -1.0, "plant.friction.viscous_Nm_s_per_rad"),
    ("plant.friction.smooth_width_rad_s", 0.0, "plant.friction.smooth_width_rad_s"),
    ("plant.friction.stribeck_velocity_rad_s", 0.0, "plant.friction.stribeck_velocity_rad_s"),
    ("plant.friction.smooth", "yes", "plant.friction.smooth"),
    ("plant.backlash.stiffness_Nm_per_rad", 0.0, "plant.backlash.stiffness_Nm_per_rad"),
    ("plant.backlash.damping_Nm_s_per_rad", -1e-3, "plant.backlash.damping_Nm_s_per_rad"),
    ("plant.gravity_m_s2", [0.0, -9.81], "plant.gravity_m_s2"),
    ("plant.base_motion.kind", "random", "plant.base_motion.kind"),
    ("plant.base_motion.amplitude_deg_s", [1.0, 0.0, 0.0], "plant.base_motion.amplitude_deg_s"),
    ("plant.base_motion.frequency_hz", [1.0, -1.0, 1.0], "plant.base_motion.frequency_hz[1]"),
    ("plant.substeps", 0, "plant.substeps"),
    ("plant.substeps", 2.5, "plant.substeps"),
    ("plant.fricton", {}, "plant.fricton"),
]


@pytest.mark.parametrize("path,value,where", BAD, ids=[f"{w}" for _, _, w in BAD])
def test_malformed_plant_value_names_key_path(path, value, where):
    with pytest.raises(ConfigError) as e:
        parse(Config, _with(path, value))
    assert e.value.path == where, str(e.value)


def test_asymmetric_inertia_matrix_rejected():
    data = _with("plant.bodies[0].inertia_kg_m2", _DELETE)
    data["plant"]["bodies"][0]["inertia_matrix_kg_m2"] = [[1e-4, 1e-5, 0], [0, 1e-4, 0],
                                                          [0, 0, 1e-4]]
    with pytest.raises(ConfigError) as e:
        parse(Config, data)
    assert e.value.path == "plant.bodies[0].inertia_matrix_kg_m2"


def test_inertia_matrix_form_equals_six_numbers():
    data = _with("plant.bodies[0].inertia_kg_m2", _DELETE)
    data["plant"]["bodies"][0]["inertia_matrix_kg_m2"] = [[6e-4, 1e-5, 0], [1e-5, 5e-4, 2e-5],
                                                          [0, 2e-5, 4e-4]]
    a = parse(Config, data).plant.bodies[0].inertia_tensor
    b = parse(Config, _with("plant.bodies[0].inertia_kg_m2",
                            [6e-4, 5e-4, 4e-4, 1e-5, 0.0, 2e-5])).plant.bodies[0].inertia_tensor
    assert a == b


def test_three_joint_gimbal_needs_bodies():
    data = read_yaml(CONFIGS / "three_axis.yaml")
    data.pop("plant")
    cfg = parse(Config, data)  # kinematics-only use of the file stays valid
    with pytest.raises(ConfigError) as e:
        plant_model_from_config(cfg)
    assert e.value.path == "plant.bodies"


def test_shipped_configs_build_plants():
    for path in sorted(CONFIGS.glob("*.yaml")):
        cfg = load_config(path)
        m = plant_model_from_config(cfg, dtype=F32)
        assert m.n_joints == cfg.gimbal.n_joints
        assert m.substeps == cfg.plant.substeps
