"""gimbal_jax.components: sensors and thermal model, one code path for NumPy and JAX;
and validation of the hardware config keys they read."""
from __future__ import annotations

import math
import subprocess
import sys
import textwrap

import numpy as np
import pytest
import yaml

from gimbal_jax.components import namespace, sensors as se, thermal as th
from gimbal_jax.config import Config, ConfigError, Hardware, parse

jax = pytest.importorskip("jax")
jnp = jax.numpy

DT = 1e-3
DEG = math.pi / 180.0


# --------------------------------------------------------------------------- namespace

def test_components_and_config_import_without_jax():
    code = ("import sys, gimbal_jax.components, gimbal_jax.config; "
            "assert 'jax' not in sys.modules, sorted(m for m in sys.modules if 'jax' in m)")
    subprocess.run([sys.executable, "-c", code], check=True)


def test_namespace_from_inputs():
    assert namespace(np.zeros(2)) is np
    assert namespace(1.0, None) is np
    assert namespace(np.zeros(2), jnp.zeros(2)) is jnp
    assert namespace((np.zeros(2), jnp.zeros(2))) is jnp  # a NamedTuple state
    seen = []

    @jax.jit
    def f(x):
        seen.append(namespace(x))
        return x

    f(np.zeros(3))
    assert seen == [jnp]


# --------------------------------------------------------------------------- NumPy ≡ JAX

def _gyro_run(xp, params, omega, normals, dt):
    """Run the gyro over a (T, n) rate history with (T, 2, n) normals, in ``xp``."""
    state = se.gyro_init(omega[0], xp)
    if xp is np:
        out = []
        for k in range(omega.shape[0]):
            state, r = se.gyro_step(params, state, omega[k], normals[k], dt, xp)
            out.append(r)
        return np.stack(out), state

    def body(s, inp):
        w, z = inp
        s, r = se.gyro_step(params, s, w, z, dt)
        return s, r

    state, out = jax.lax.scan(body, state, (omega, normals))
    return out, state


def test_gyro_numpy_and_jax_jit_agree():
    rng = np.random.default_rng(0)
    T, n = 300, 2
    t = np.arange(T) * DT
    omega = np.stack([0.5 * np.sin(2 * np.pi * 3 * t), 9.0 * np.cos(2 * np.pi * 7 * t)], 1)
    normals = rng.standard_normal((T, 2, n))
    kw = dict(noise_density=0.014 * DEG, bias=np.array([0.01, -0.02]),
              bias_random_walk=1e-3, bandwidth_hz=116.0, full_scale=8.0,
              resolution=500.0 / 32768 * DEG)
    ref, s_np = _gyro_run(np, se.gyro_params(**kw, n=n, xp=np), omega, normals, DT)
    run = jax.jit(lambda o, z: _gyro_run(jnp, se.gyro_params(**kw, n=n, xp=jnp), o, z, DT))
    out, s_j = run(jnp.asarray(omega), jnp.asarray(normals))
    lsb = kw["resolution"]
    np.testing.assert_allclose(np.asarray(out), ref, rtol=0, atol=1.001 * lsb)  # ≤ 1 LSB
    assert np.mean(np.asarray(out) == ref) > 0.98
    np.testing.assert_allclose(np.asarray(s_j.filtered), s_np.filtered, rtol=1e-5, atol=1e-6)
    assert np.max(np.abs(ref[:, 1])) == pytest.approx(8.0)  # the clip is active


def test_gyro_under_vmap_matches_the_batched_call():
    rng = np.random.default_rng(6)
    B, n = 5, 2
    p = se.gyro_params(0.014 * DEG, 0.01, 1e-3, 116.0, 8.0, 1e-4, n=n, xp=jnp)
    s0 = se.gyro_init(jnp.zeros((B, n)))
    w = jnp.asarray(rng.normal(size=(B, n)))
    z = jnp.asarray(rng.standard_normal((B, 2, n)))
    step = jax.vmap(lambda s, o, zz: se.gyro_step(p, s, o, zz, DT), in_axes=(0, 0, 0))
    s_v, r_v = jax.jit(step)(s0, w, z)
    s_b, r_b = se.gyro_step(p, s0, w, jnp.swapaxes(z, 0, 1), DT)   # (2, B, n) draws
    np.testing.assert_allclose(np.asarray(r_v), np.asarray(r_b), atol=1.001e-4)
    np.testing.assert_allclose(np.asarray(s_v.walk), np.asarray(s_b.walk), rtol=1e-6)


def test_encoders_numpy_and_jax_jit_agree():
    rng = np.random.default_rng(1)
    cpr, N = 16384.0, 14.0
    # shaft positions 0.5 ± 0.3 count off the count edges, so float32 and float64 agree
    x = rng.integers(-50_000, 50_000, 64) + 0.5 + rng.uniform(-0.3, 0.3, 64)
    theta = (x * 2 * np.pi / cpr).astype(np.float32)
    ref = se.motor_encoder(theta, cpr, N, xp=np)
    got = jax.jit(lambda a: se.motor_encoder(a, cpr, N))(jnp.asarray(theta))
    np.testing.assert_array_equal(np.asarray(got.counts), ref.counts)
    np.testing.assert_allclose(np.asarray(got.angle), ref.angle, rtol=1e-6)

    q = rng.uniform(-3.0, 3.0, 64).astype(np.float32)
    bits = 16  # float32 resolves 16-bit counts of a turn exactly
    ref = se.absolute_encoder(q, bits, xp=np)
    got = jax.jit(lambda a: se.absolute_encoder(a, bits))(jnp.asarray(q))
    assert np.mean(np.asarray(got.counts) == ref.counts) > 0.95
    np.testing.assert_allclose(np.asarray(got.angle), ref.angle, atol=2 * 2 * np.pi / 2 ** bits)


def test_thermal_numpy_and_jax_jit_agree():
    T = 2000
    power = 4.0 * (1 + np.sin(np.arange(T) * 2 * np.pi * DT))[:, None] * np.array([1.0, 0.5])
    p_np = th.thermal_params(5.0, 20.0, 9.0, 500.0)
    c_np = th.thermal_discretise(p_np, DT)
    s = th.thermal_init(np.zeros(2))
    for k in range(T):
        s = th.thermal_step(c_np, s, power[k])

    @jax.jit
    def run(pw):
        c = th.thermal_discretise(th.thermal_params(*(jnp.float32(v) for v in
                                                       (5.0, 20.0, 9.0, 500.0))), DT)
        s0 = th.thermal_init(jnp.zeros(2))
        return jax.lax.scan(lambda st, p: (th.thermal_step(c, st, p), None), s0, pw)[0]

    sj = run(jnp.asarray(power, dtype=jnp.float32))
    np.testing.assert_allclose(np.asarray(sj.winding), s.winding, rtol=2e-4)
    np.testing.assert_allclose(np.asarray(sj.housing), s.housing, rtol=2e-4)


# --------------------------------------------------------------------------- encoders

def test_mid_count_reconstruction_has_no_bias_and_floor_would():
    rng = np.random.default_rng(2)
    cpr, N = 4096.0 * 4, 14.0
    theta = rng.uniform(-200.0, 200.0, 200_000)           # motor rad, many counts
    rd = se.motor_encoder(theta, cpr, N, xp=np)
    count = 2 * np.pi / cpr / N                           # one count at the load
    err = (rd.angle - theta / N) / count
    assert abs(err.mean()) < 0.005
    assert err.min() >= -0.5 - 1e-9 and err.max() < 0.5 + 1e-9
    floor_err = (rd.counts * 2 * np.pi / cpr / N - theta / N) / count
    assert floor_err.mean() == pytest.approx(-0.5, abs=0.005)   # the bias mid-count removes


def test_encoder_noise_and_absolute_wrap():
    rng = np.random.default_rng(3)
    theta = np.full(100_000, 0.123)
    noisy = se.encoder_counts(theta, 16384.0, 2.0, rng.standard_normal(theta.shape), xp=np)
    clean = se.encoder_counts(theta, 16384.0, xp=np)
    assert np.std(noisy - clean) == pytest.approx(2.0, rel=0.03)
    # an 18-bit absolute encoder: reading in [−π, π), within half a count of the wrapped truth
    q = rng.uniform(-12.0, 12.0, 50_000)
    rd = se.absolute_encoder(q, 18, xp=np)
    assert rd.angle.min() >= -np.pi and rd.angle.max() < np.pi
    assert rd.counts.min() >= -2 ** 17 and rd.counts.max() < 2 ** 17
    wrapped = (q + np.pi) % (2 * np.pi) - np.pi
    err = (rd.angle - wrapped + np.pi) % (2 * np.pi) - np.pi
    assert np.max(np.abs(err)) <= 0.5 * 2 * np.pi / 2 ** 18 * (1 + 1e-6)
    assert abs(err.mean()) < 0.01 * 2 * np.pi / 2 ** 18


# --------------------------------------------------------------------------- gyro

def _ideal(**over):
    kw = dict(noise_density=0.0, bias=0.0, bias_random_walk=0.0, bandwidth_hz=1e12,
              full_scale=1e6, resolution=1e-12)
    kw.update(over)
    return se.GyroParams(**kw)


def test_gyro_white_noise_sd_matches_noise_density():
    rng = np.random.default_rng(4)
    nd, n = 0.014 * DEG, 40_000
    # bandwidth far above Nyquist: α = 1, the output is the white input noise itself
    p = _ideal(noise_density=nd)
    assert se.gyro_alpha(p.bandwidth_hz, DT, np) == 1.0
    s = se.gyro_init(np.zeros(n), np)
    s, r = se.gyro_step(p, s, np.zeros(n), rng.standard_normal((2, n)), DT, np)
    assert np.std(r) == pytest.approx(nd * math.sqrt(1 / (2 * DT)), rel=0.02)
    # with the 116 Hz filter, stationary variance α/(2 − α) of the input's
    p = _ideal(noise_density=nd, bandwidth_hz=116.0)
    a = float(se.gyro_alpha(116.0, DT, np))
    s = se.gyro_init(np.zeros(n), np)
    for _ in range(60):
        s, r = se.gyro_step(p, s, np.zeros(n), rng.standard_normal((2, n)), DT, np)
    want = nd * math.sqrt(1 / (2 * DT)) * math.sqrt(a / (2 - a))
    assert np.std(r) == pytest.approx(want, rel=0.02)


def test_gyro_bias_random_walk_variance_grows_linearly():
    rng = np.random.default_rng(5)
    rrw, n = 0.01, 40_000
    p = _ideal(bias_random_walk=rrw)
    s = se.gyro_init(np.zeros(n), np)
    var = {}
    for k in range(1, 401):
        s, _ = se.gyro_step(p, s, np.zeros(n), rng.standard_normal((2, n)), DT, np)
        if k in (100, 400):
            var[k] = np.var(s.walk)
    for k, v in var.items():
        assert v == pytest.approx(rrw ** 2 * k * DT, rel=0.03)
    assert var[400] / var[100] == pytest.approx(4.0, rel=0.04)


def test_gyro_filter_dc_gain_quantisation_clip_and_bias():
    n = 3
    lsb = 500.0 / 32768 * DEG
    p = _ideal(bandwidth_hz=116.0, resolution=lsb, full_scale=2.0, bias=np.array([0, 0.01, 0]))
    w = np.array([0.3, 0.3, 5.0])                          # the last one beyond full scale
    s = se.gyro_init(np.zeros(n), np)
    a = float(se.gyro_alpha(116.0, DT, np))
    assert a == pytest.approx(1 - math.exp(-2 * math.pi * 116.0 * DT))
    s, r = se.gyro_step(p, s, w, np.zeros((2, n)), DT, np)
    np.testing.assert_allclose(s.filtered, a * (w + p.bias))  # one exact filter step
    for _ in range(500):
        s, r = se.gyro_step(p, s, w, np.zeros((2, n)), DT, np)
    np.testing.assert_allclose(s.filtered, w + p.bias, rtol=1e-12)  # DC gain 1
    assert abs(r[0] - 0.3) <= lsb / 2 and abs(r[1] - 0.31) <= lsb / 2
    np.testing.assert_allclose(r[:2] / lsb, np.round(r[:2] / lsb), atol=1e-9)
    assert r[2] == 2.0                                    # clipped to +FS


def test_gyro_params_from_config_converts_degrees():
    g = Hardware().gyro
    p = se.gyro_params_from_config(g, np.array([1.0, -2.0]), 2, np)
    np.testing.assert_allclose(p.bias, np.array([1.0, -2.0]) * g.bias_deg_s * DEG)
    np.testing.assert_allclose(p.noise_density, g.noise_density_deg_s_rthz * DEG)
    assert p.full_scale.shape == (2,)


# --------------------------------------------------------------------------- delay line

@pytest.mark.parametrize("d", [0, 1, 3])
def test_delay_line_delays_by_exactly_d_samples(d):
    T, n = 12, 2
    x = np.arange(T * n, dtype=np.float32).reshape(T, n) + 1.0
    want = np.concatenate([np.repeat(x[:1], d, 0), x[:T - d]], 0)

    @jax.jit
    def run(xs):
        buf = se.delay_init(d, xs[0])
        return jax.lax.scan(lambda b, xk: se.delay_step(b, xk), buf, xs)[1]

    np.testing.assert_array_equal(np.asarray(run(jnp.asarray(x))), want)
    buf, out = se.delay_init(d, x[0], np), []
    assert buf.shape == (d, n)
    for xk in x:
        buf, z = se.delay_step(buf, xk, np)
        out.append(z)
    np.testing.assert_array_equal(np.stack(out), want)


def test_delay_samples_rounds_to_whole_samples():
    assert se.delay_samples(0.0, 1000.0) == 0
    assert se.delay_samples(2.4e-3, 1000.0) == 2
    with pytest.raises(ValueError):
        se.delay_samples(-1e-3, 1000.0)


# --------------------------------------------------------------------------- thermal

P22 = th.thermal_params(5.0, 20.0, 9.0, 500.0)   # Faulhaber 2232 SR data sheet


def _A(p):
    return np.array([[-1 / (p.R1 * p.C1), 1 / (p.R1 * p.C1)],
                     [1 / (p.R1 * p.C2), -(1 / p.R1 + 1 / p.R2) / p.C2]])


@pytest.mark.parametrize("dt", [1e-3, 1.0, 300.0])
def test_thermal_step_is_the_exact_matrix_exponential(dt):
    from scipy.linalg import expm
    c = th.thermal_discretise(P22, dt)
    D = np.array([[c.d11, c.d12], [c.d21, c.d22]])
    np.testing.assert_allclose(D, expm(_A(P22) * dt) - np.eye(2), rtol=1e-9, atol=1e-15)


def test_thermal_steady_state_and_time_constants():
    P = np.array([1.0, 4.0])
    ss = th.thermal_steady_state(P22, P)
    np.testing.assert_allclose(ss.winding, P * 25.0)
    np.testing.assert_allclose(ss.housing, P * 20.0)
    c = th.thermal_discretise(P22, DT)
    s = th.thermal_step(c, ss, P)                          # the fixed point stays put
    np.testing.assert_allclose(s.winding, ss.winding, rtol=1e-12)
    # from cold: initial winding slope P/C1 = P R_th1/τ_w1, the housing does not move yet
    s = th.thermal_step(c, th.thermal_init(P), P)
    np.testing.assert_allclose(s.winding, P * DT * 5.0 / 9.0, rtol=1e-3)
    assert np.all(s.housing < 1e-3 * s.winding)
    # long run with 1 s steps reaches P (R_th1 + R_th2); 1000 × 1 ms equals one 1 s step
    c1 = th.thermal_discretise(P22, 1.0)
    s1 = th.thermal_step(c1, th.thermal_init(P), P)
    s = th.thermal_init(P)
    for _ in range(1000):
        s = th.thermal_step(c, s, P)
    np.testing.assert_allclose(s.winding, s1.winding, rtol=1e-9)
    s = th.thermal_init(P)
    for _ in range(10_000):
        s = th.thermal_step(c1, s, P)
    np.testing.assert_allclose(s.winding, P * 25.0, rtol=1e-6)
    tf, ts = th.thermal_time_constants(P22)
    assert tf == pytest.approx(9.0, rel=0.1) and ts == pytest.approx(500.0, rel=0.1)
    ev = np.sort(-1 / np.linalg.eigvals(_A(P22)).real)
    np.testing.assert_allclose([tf, ts], ev, rtol=1e-9)


def test_rated_current_winding_flag_and_i2t():
    i_n = th.rated_current(5.0, 20.0, 4.09, 125.0, 25.0)
    r_hot = th.winding_resistance(4.09, 125.0)
    assert r_hot == pytest.approx(4.09 * (1 + 0.0039 * 103))
    ss = th.thermal_steady_state(P22, th.copper_loss(i_n, r_hot))
    assert ss.winding == pytest.approx(100.0)              # exactly at 125 °C from 25 °C
    assert float(Hardware().motor.rated_current_A) == pytest.approx(i_n, abs=1e-4)
    flag = th.winding_over_limit(np.array([99.0, 100.5]), 25.0, 125.0)
    assert flag.tolist() == [False, True]
    t = np.arange(100_000) * 1e-5                          # 1 s of a 10 Hz, 2 A sinusoid
    acc = th.i2t_accumulate(0.0, 2.0 * np.sin(2 * np.pi * 10 * t), 1e-5).sum()
    assert th.rms_current(acc, 1.0) == pytest.approx(2 / math.sqrt(2), rel=1e-4)
    assert th.i2t_ratio(2 * i_n, i_n) == pytest.approx(4.0)


# --------------------------------------------------------------------------- config

def _cfg(hardware: str):
    text = ("gimbal:\n  joints:\n"
            "    - {name: azimuth, axis: [0, 0, 1]}\n    - {name: elevation, axis: [0, 1, 0]}\n"
            "hardware:\n" + textwrap.indent(textwrap.dedent(hardware), "  "))
    return parse(Config, yaml.safe_load(text))


def test_hardware_defaults_are_the_data_sheet_values():
    m = Hardware().motor
    assert (m.resistance_ohm, m.inductance_H, m.torque_constant_Nm_per_A,
            m.back_emf_V_s_per_rad, m.rotor_inertia_kg_m2, m.no_load_current_A) == \
        (4.09, 178e-6, 16e-3, 16e-3, 3.8e-7, 0.018)
    assert m.rated_current_A == pytest.approx(0.8353, abs=1e-4)
    hw = _cfg("gyro: {present: true, delay_s: 0.002}\nload_encoder: {present: true, bits: 20}\n"
              "encoder: {delay_s: 0.001}\nambient_temperature_C: 40\n").hardware
    assert hw.gyro.present and hw.gyro.delay_s == 0.002 and hw.load_encoder.bits == 20
    assert hw.encoder.delay_s == 0.001 and hw.ambient_temperature_C == 40.0
    assert not Hardware().gyro.present and not Hardware().load_encoder.present


BAD = [
    ("motor:\n  rated_current_A: -0.5\n", "hardware.motor.rated_current_A", "> 0"),
    ("motor:\n  rated_current_A: .nan\n", "hardware.motor.rated_current_A", "finite"),
    ("motor:\n  thermal_resistance_winding_housing_K_per_W: 0\n",
     "hardware.motor.thermal_resistance_winding_housing_K_per_W", "> 0"),
    ("motor:\n  thermal_resistance_housing_ambient_K_per_W: five\n",
     "hardware.motor.thermal_resistance_housing_ambient_K_per_W", "expected a number"),
    ("motor:\n  thermal_time_constant_winding_s: -9\n",
     "hardware.motor.thermal_time_constant_winding_s", "> 0"),
    ("motor:\n  thermal_time_constant_housing_s: .inf\n",
     "hardware.motor.thermal_time_constant_housing_s", "finite"),
    ("motor:\n  max_winding_temperature_C: true\n",
     "hardware.motor.max_winding_temperature_C", "expected a number"),
    ("ambient_temperature_C: -300\n", "hardware.ambient_temperature_C", "> -273.15"),
    ("ambient_temperature_C: 130\n", "hardware.ambient_temperature_C",
     "below motor.max_winding_temperature_C"),
    ("encoder: {delay_s: -0.001}\n", "hardware.encoder.delay_s", ">= 0"),
    ("encoder: {delay_s: 5}\n", "hardware.encoder.delay_s", "<= 1.0"),
    ("load_encoder: {present: 1}\n", "hardware.load_encoder.present", "true or false"),
    ("load_encoder: {model: 18}\n", "hardware.load_encoder.model", "expected a string"),
    ("load_encoder: {bits: 9}\n", "hardware.load_encoder.bits", ">= 10"),
    ("load_encoder: {bits: 33}\n", "hardware.load_encoder.bits", "<= 32"),
    ("load_encoder: {bits: 18.5}\n", "hardware.load_encoder.bits", "expected an integer"),
    ("load_encoder: {noise_counts: -1}\n", "hardware.load_encoder.noise_counts", ">= 0"),
    ("load_encoder: {delay_s: .nan}\n", "hardware.load_encoder.delay_s", "finite"),
    ("load_encoder: {bitz: 18}\n", "hardware.load_encoder.bitz", "did you mean 'bits'"),
    ("gyro: {present: yes please}\n", "hardware.gyro.present", "true or false"),
    ("gyro: {model: [a]}\n", "hardware.gyro.model", "expected a string"),
    ("gyro: {noise_density_deg_s_rthz: -0.01}\n", "hardware.gyro.noise_density_deg_s_rthz",
     ">= 0"),
    ("gyro: {bias_deg_s: .nan}\n", "hardware.gyro.bias_deg_s", "finite"),
    ("gyro: {bias_random_walk_deg_s_rts: -1.0e-4}\n",
     "hardware.gyro.bias_random_walk_deg_s_rts", ">= 0"),
    ("gyro: {bandwidth_hz: 0}\n", "hardware.gyro.bandwidth_hz", "> 0"),
    ("gyro: {full_scale_deg_s: -500}\n", "hardware.gyro.full_scale_deg_s", "> 0"),
    ("gyro: {resolution_deg_s: 0}\n", "hardware.gyro.resolution_deg_s", "> 0"),
    ("gyro: {resolution_deg_s: 600}\n", "hardware.gyro.resolution_deg_s",
     "at most full_scale_deg_s"),
    ("gyro: {delay_s: fast}\n", "hardware.gyro.delay_s", "expected a number"),
    ("gyro: {noise_density: 0.01}\n", "hardware.gyro.noise_density", "unknown key"),
]


@pytest.mark.parametrize("section,path,fragment", BAD, ids=[b[1].split(".", 1)[1] + ":" +
                                                            b[0].strip() for b in BAD])
def test_bad_component_key_gives_one_config_error(section, path, fragment):
    with pytest.raises(ConfigError) as info:
        _cfg(section)
    e = info.value
    assert e.path == path
    assert fragment in str(e) and "\n" not in str(e)


def test_bad_gyro_key_on_the_command_line(tmp_path, run_cli):
    from conftest import assert_one_line_error
    path = tmp_path / "c.yaml"
    path.write_text("gimbal:\n  joints:\n    - {name: azimuth, axis: [0, 0, 1]}\n"
                    "hardware:\n  gyro: {bandwidth_hz: -5}\n")
    rc, _, err = run_cli(["solve", "--config", path])
    assert_one_line_error(rc, err, str(path), "hardware.gyro.bandwidth_hz", "> 0")
