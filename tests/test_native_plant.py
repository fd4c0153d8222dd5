"""The native plant (gimbal_jax/firmware/plant/gjx_plant.cpp, a C++ port of the NumPy twin's
two-axis fast path ``twin.plant.step_info_two_axis``) against the NumPy twin: bit for bit
(every state field, every StepInfo field, compared as bytes) over long random voltage and
disturbance sequences on two_axis.yaml (backlash contact, stick/slip) and
two_axis_stabilised.yaml (direct drive, the structural mode as the coupling, cable and
cogging, encoder noise and eccentricity), over the plant's options (exact rigid terms,
smooth friction, Stribeck, the current limit, no free play, a tilted still base); the
``NativePlantTwin`` against ``PlantTwin`` with a disturbance scenario and the encoder
readings; a plant it does not cover refused in one line; and the ASan + UBSan build of
the same source (a standalone driver: an ASan runtime cannot be loaded by ctypes) equal
to the NumPy twin too.  Skipped without g++."""
from __future__ import annotations

import os
import pathlib
import subprocess
import zlib

import numpy as np
import pytest

from gimbal_jax.components.base_motion import sinusoid
from gimbal_jax.components.plant_arrays import base_fields
from gimbal_jax.config import load_config
from gimbal_jax.firmware import native
from gimbal_jax.twin import plant as P

CONFIGS = pathlib.Path(__file__).resolve().parent.parent / "configs" / "gimbal"
TWO = P.params_from_config(load_config(CONFIGS / "two_axis.yaml"))
STAB = P.params_from_config(load_config(CONFIGS / "two_axis_stabilised.yaml"))
DT = {"two_axis": 1e-3, "stabilised": 2.5e-4}


@pytest.fixture(scope="module")
def NP():
    if native.compiler() is None:
        pytest.skip("no g++ (Debian package g++) to build the native plant")
    from gimbal_jax.firmware import native_plant
    native_plant.load_plant()
    return native_plant


def _variant(base, **changes):
    p = dict(base)
    p.update({k: np.asarray(v) for k, v in changes.items()})
    return p


#: (params, period s, periods): the two configs at length, the options of the fast path
CASES = {
    "two_axis": (TWO, DT["two_axis"], 1500),
    "stabilised": (STAB, DT["stabilised"], 1500),
    "two_axis_rigid_every_1": (_variant(TWO, rigid_every=1), 1e-3, 300),
    "two_axis_smooth_friction": (_variant(TWO, friction_smooth=1.0), 1e-3, 300),
    "two_axis_smooth_stribeck_exact": (_variant(TWO, friction_smooth=1.0, stribeck=[0.002, 0.003],
                                                rigid_every=1), 1e-3, 300),
    "two_axis_stribeck": (_variant(TWO, stribeck=[0.002, 0.003]), 1e-3, 300),
    "two_axis_current_limit": (_variant(TWO, current_limit=[0.3, 0.2]), 1e-3, 300),
    "two_axis_no_backlash": (_variant(TWO, backlash_width=[0.0, 0.01]), 1e-3, 300),
    "stabilised_substeps_4_rigid_2": (_variant(STAB, substeps=4, rigid_every=2), 2.5e-4, 300),
}


def _policy(p, T, rng):
    """A closed-loop drive (k, state) -> (voltage (2,) V, disturbance (2,) N m): held
    segments of a PD law to a random target within ±0.6 rad (its far moves saturate at the
    supply), of rest (0 V: the joints coast to a Coulomb stop) and of random creep near the
    friction level, under a random held disturbance torque."""
    supply = float(np.max(p["supply_voltage"]))
    kp = 0.5 * supply / 0.05                        # saturates beyond 0.05 rad of error
    seg = []
    k = 0
    while k < T:
        n = int(rng.integers(10, 120))
        seg.append((k + n, rng.choice(["pd", "pd", "rest", "creep"]), rng.uniform(-0.6, 0.6, 2),
                    rng.uniform(-1.0, 1.0, 2) * rng.choice([0.02, 0.3], size=2),
                    rng.choice([0.0, 2e-3, 0.03], size=2) * rng.normal(size=2)))
        k += n
    it = iter(seg)
    cur = [next(it)]

    def drive(k, s):
        if k >= cur[0][0]:
            cur[0] = next(it)
        _, mode, target, creep, tau = cur[0]
        if mode == "pd":
            v = kp * (target - s.q) - 0.1 * kp * s.qd
        elif mode == "rest":
            v = np.zeros(2)
        else:
            v = creep.copy()
        return v, tau
    return drive


def _same_bytes(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def _check_run(NP, p, dt, T, drive, state=None):
    """Steps both from the same state under ``drive`` (on the NumPy state); returns
    (NumPy states, inputs (T, 4), the first difference (period, field, NumPy, native) or None)."""
    lib = NP.load_plant()
    c = lib.pack(p, dt, None if state is None else state.base_rotation)
    s_np = s_nat = state or P.init(p)
    states, inputs = [], []
    for k in range(T):
        v, tau = drive(k, s_np)
        inputs.append(np.concatenate([v, tau]))
        s_np, i_np = P.step_info(p, s_np, v, tau, dt)
        s_nat, i_nat = lib.step(c, s_nat, v, tau, dt)
        for f in P.PlantState._fields:
            if not _same_bytes(getattr(s_np, f), getattr(s_nat, f)):
                return states, inputs, (k, "state." + f, getattr(s_np, f), getattr(s_nat, f))
        for f in P.StepInfo._fields:
            if not _same_bytes(getattr(i_np, f), getattr(i_nat, f)):
                return states, inputs, (k, "info." + f, getattr(i_np, f), getattr(i_nat, f))
        states.append((s_np, i_np))
    return states, np.array(inputs), None


@pytest.mark.parametrize("case", list(CASES))
def test_native_plant_equals_numpy_twin_bit_for_bit(NP, case):
    p, dt, T = CASES[case]
    drive = _policy(p, T, np.random.default_rng(zlib.crc32(case.encode())))
    states, _, diff = _check_run(NP, p, dt, T, drive)
    assert diff is None, f"period {diff[0]}: {diff[1]} NumPy {diff[2]!r} native {diff[3]!r}"
    # what the sequence went through: saturation; in hard friction mode stick/slip (a joint
    # exactly at rest); with free play both flanks and the gap of the backlash
    st = [s for s, _ in states]
    q, qd = np.array([s.q for s in st]), np.array([s.qd for s in st])
    delta = np.array([s.theta for s in st]) / p["gear_ratio"] - q
    half = 0.5 * np.asarray(p["backlash_width"], float)
    assert any(np.any(i.voltage_saturated) for _, i in states), "never saturated"
    if float(p["friction_smooth"]) < 0.5 and (T >= 1000 or case.startswith("two_axis")):
        assert np.sum(qd == 0.0) > (10 if T >= 1000 else 0), "no stick/slip in the sequence"
    if np.all(half > 0):
        assert np.sum(delta > half) > 20 and np.sum(delta < -half) > 20, "no contact"
        assert np.sum(np.abs(delta) < half) > 20, "never in the gap"
    if case == "two_axis_current_limit":
        assert any(np.any(i.current_limited) for _, i in states), "the limit never acted"


def test_tilted_still_base_bit_for_bit(NP):
    """A still base with a tilted attitude (gravity in base axes R_bᵀ g), from a moving
    state: :func:`native_plant.step_info` packs g_base from the state's R_b."""
    rng = np.random.default_rng(5)
    th = 0.4
    Rb = np.array([[1.0, 0.0, 0.0], [0.0, np.cos(th), -np.sin(th)], [0.0, np.sin(th), np.cos(th)]])
    s0 = P.init(TWO, q0=[0.3, -0.2], qd0=[0.5, -0.1])._replace(base_rotation=Rb)
    _, inputs, diff = _check_run(NP, TWO, 1e-3, 300, _policy(TWO, 300, rng), s0)
    assert diff is None, diff
    v, tau = inputs[0][:2], inputs[0][2:]
    s_np, i_np = P.step_info(TWO, s0, v, tau, 1e-3)
    s_nat, i_nat = NP.step_info(TWO, s0, v, tau, 1e-3)
    assert _same_bytes(s_np.q, s_nat.q) and _same_bytes(i_np.tau_drive, i_nat.tau_drive)


@pytest.mark.parametrize("name,dt,periods", [("two_axis_stabilised.yaml", 2.5e-4, 1200),
                                             ("two_axis.yaml", 1e-3, 600)])
def test_native_plant_twin_equals_plant_twin_with_scenario_and_encoders(NP, name, dt, periods):
    """The device's plant object: disturbance S2 (seeded); on the stabilised design the
    cable and cogging torque and the 20-bit load-side encoder with noise and eccentricity,
    on two_axis.yaml the motor-side encoder through the gearhead; read every period: the
    same counts and angles, state, terminal voltage and mean current as PlantTwin's."""
    from gimbal_jax.twin.gimbal import PlantTwin
    cfg = load_config(CONFIGS / name)
    a = PlantTwin(cfg, seed=3, scenario="S2", scenario_seed=11)
    b = NP.NativePlantTwin(cfg, seed=3, scenario="S2", scenario_seed=11)
    a.steps = b.steps = int(round(1.0 / dt)) - 100   # S2's window opens at 1 s, 100 periods on
    drive = _policy(a.params, periods, np.random.default_rng(9))
    for k in range(periods):
        v, _ = drive(k, a.state)
        a.step(v, dt)
        b.step(v, dt)
        ca, qa = a.encoder()
        cb, qb = b.encoder()
        assert _same_bytes(ca, cb) and _same_bytes(qa, qb), k
        for f in ("q", "qd", "theta", "omega", "current", "q_lo", "theta_lo"):
            assert _same_bytes(getattr(a.state, f), getattr(b.state, f)), (k, f)
        assert a.state.t == b.state.t and a.state.t_lo == b.state.t_lo
        assert _same_bytes(a.voltage, b.voltage) and _same_bytes(a.current, b.current)
        assert _same_bytes(a.torque, b.torque)
    assert np.any(a.torque != 0.0)


@pytest.mark.parametrize("what,p,fragment", [
    ("moving base", _variant(TWO, **base_fields(sinusoid([0.2, -0.15, 0.3], [1.3, 2.0, 0.7]))),
     "a moving base"),
    ("three joints", P.params_from_config(load_config(CONFIGS / "three_axis.yaml")), "3 joints"),
])
def test_a_plant_the_port_does_not_cover_is_refused(NP, what, p, fragment):
    with pytest.raises(NP.NativePlantUnsupported) as e:
        NP.load_plant().pack(p, 1e-3)
    msg = str(e.value)
    assert fragment in msg and "--plant-impl numpy" in msg and "\n" not in msg


def test_virtual_device_refuses_a_moving_base_in_one_line(NP, run_cli, tmp_path):
    from conftest import assert_one_line_error
    text = (CONFIGS / "two_axis.yaml").read_text()
    assert "    kind: none                        # fixed base" in text
    cfg = tmp_path / "moving.yaml"
    cfg.write_text(text.replace("    kind: none                        # fixed base",
                                "    kind: ship                        # fixed base", 1))
    rc, out, err = run_cli(["virtual-device", "--config", str(cfg), "--plant-impl", "native",
                            "--max-seconds", "1"])
    assert_one_line_error(rc, err, "--plant-impl native", "moving base")
    assert out == ""


def test_virtual_device_auto_falls_back_to_numpy_with_a_note(NP, run_cli, tmp_path):
    """--firmware native picks the native plant where it covers the plant (auto); over a
    moving base it says so on stderr and serves the NumPy twin (exit 0); --plant-impl
    native on the kinematic plant is one line."""
    from conftest import assert_one_line_error
    text = (CONFIGS / "two_axis.yaml").read_text()
    cfg = tmp_path / "moving.yaml"
    cfg.write_text(text.replace("    kind: none                        # fixed base",
                                "    kind: ship                        # fixed base", 1))
    rc, out, err = run_cli(["virtual-device", "--config", str(cfg), "--firmware", "native",
                            "--max-seconds", "0.2"])
    assert rc == 0, err
    assert "the native plant does not run here (a moving base" in err
    assert "over the NumPy plant twin" in err
    rc, out, err = run_cli(["virtual-device", "--firmware", "native", "--max-seconds", "0.2"])
    assert rc == 0, err
    assert "over the plant twin in native code (libgjxplant-" in err
    rc, out, err = run_cli(["virtual-device", "--plant", "kinematic", "--plant-impl", "native",
                            "--max-seconds", "0.2"])
    assert_one_line_error(rc, err, "--plant-impl native", "kinematic")


def _asan_driver():
    from gimbal_jax.firmware import HOST_FLAGS
    from gimbal_jax.firmware.native_plant import PLANT_DIR
    import tempfile
    srcs = [os.path.join(PLANT_DIR, f) for f in ("gjx_plant.cpp", "gjx_plant_main.cpp")]
    flags = [*HOST_FLAGS, "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all",
             "-fno-omit-frame-pointer"]
    key = native._files_hash(srcs, " ".join([native.compiler(), *flags]).encode())
    d = os.path.join(tempfile.gettempdir(), f"gjx-firmware-{os.getuid()}")
    os.makedirs(d, exist_ok=True)
    exe = os.path.join(d, f"gjx_plant_asan-{key}")
    if not os.path.exists(exe):
        tmp = f"{exe}.{os.getpid()}"
        r = subprocess.run([native.compiler(), *flags, *srcs, "-o", tmp], capture_output=True,
                           text=True)
        assert r.returncode == 0 and not r.stderr, r.stderr[-3000:]
        os.replace(tmp, exe)
    return exe


@pytest.mark.parametrize("case", ["two_axis", "stabilised", "two_axis_smooth_stribeck_exact"])
def test_sanitizer_build_equals_numpy_twin(NP, case):
    """The ASan + UBSan build (any report aborts it, exit status non-zero) over 300 periods:
    the same bytes as the NumPy twin."""
    import ctypes as C
    exe = _asan_driver()
    p, dt, _ = CASES[case]
    T = 300
    states, inputs, diff = _check_run(NP, p, dt, T, _policy(p, T, np.random.default_rng(21)))
    assert diff is None, diff
    c = NP.NativePlant.pack(p, dt)
    head = (bytes(C.string_at(C.addressof(c), C.sizeof(c))) + np.zeros(16).tobytes()
            + np.int32(T).tobytes() + np.float64(dt).tobytes())
    r = subprocess.run([exe], input=head + inputs.astype(np.float64).tobytes(),
                       capture_output=True, timeout=120,
                       env={**os.environ, "ASAN_OPTIONS": "detect_leaks=1",
                            "UBSAN_OPTIONS": "print_stacktrace=1"})
    assert r.returncode == 0 and not r.stderr, r.stderr.decode()[-3000:]
    out = np.frombuffer(r.stdout, np.float64).reshape(T, 36)
    for k, (s, info) in enumerate(states):
        want = np.concatenate([s.q, s.qd, s.theta, s.omega, s.current, s.q_lo, s.theta_lo,
                               [s.t, s.t_lo], *[np.asarray(getattr(info, f), float)
                                                for f in P.StepInfo._fields]])
        assert want.tobytes() == out[k].tobytes(), k


def test_gravity_torque_equals_the_numpy_rnea_to_round_off(NP):
    """The stabilised controller's τ_g(q) from the native plant (the fast path's RNEA)
    against twin/gimbal.py ``gravity_torque`` (the general NumPy RNEA) over 2000 random
    poses: bit-identical on all of them on this machine (a different summation order of
    the general path's matrix products would differ by round-off, so the test allows a
    relative 1e-14 of the largest torque, and after the float32 rounding the core applies
    a differing value on at most 1 % of the poses)."""
    from gimbal_jax.twin.gimbal import gravity_torque
    cfg = load_config(CONFIGS / "two_axis_stabilised.yaml")
    twin = NP.NativePlantTwin(cfg)
    rng = np.random.default_rng(4)
    worst, f32_diff = 0.0, 0
    for q in rng.uniform(-3.0, 3.0, (2000, 2)):
        a, b = gravity_torque(twin.params, q), twin.gravity_torque(q)
        worst = max(worst, float(np.max(np.abs(a - b))) / float(np.max(np.abs(a))))
        f32_diff += int(np.any(a.astype(np.float32) != b.astype(np.float32)))
    assert worst <= 1e-14, worst
    assert f32_diff <= 20, f32_diff
