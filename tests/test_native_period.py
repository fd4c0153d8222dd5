"""The native virtual device's one-call period (host/gjx_twin_capi.cpp, firmware/virtual.py
``NativeFirmware._tick_native``) equals the Python period it replaces bit for bit: the same
bytes on the wire, plant state, voltage and current, period after period, with encoder
noise, a disturbance scenario, the cable and cogging torque and both controllers; and the
transport passes the core's telemetry bytes on unchanged unless a telemetry fault edits
them."""
from __future__ import annotations

import numpy as np
import pytest

from gimbal_jax.config import load_config
from gimbal_jax.hil import protocol as pr
from gimbal_jax.hil.transport import DeviceTransport, Faults
from gimbal_jax.twin.gimbal import PlantTwin, controller_gains

from conftest import CONFIGS

pytestmark = pytest.mark.usefixtures("_native_build")


@pytest.fixture(scope="module")
def _native_build():
    from gimbal_jax.firmware import native
    if native.compiler() is None:
        pytest.skip(f"no C++ compiler {native.compiler_name()!r} (Debian package g++)")
    native.build_library()


def _devices(name, periods_offset, scenario="S2"):
    """(fast, python period over the native plant, python period over the NumPy twin,
    dt) for config ``name``: seeded encoder noise, the scenario 100 periods before S2's
    window opens."""
    from gimbal_jax.firmware.native_plant import NativePlantTwin
    from gimbal_jax.firmware.virtual import NativeFirmware
    cfg = load_config(CONFIGS / name)
    kind, gains = controller_gains(cfg)
    dt = 1.0 / float(cfg.hardware.control_rate_hz)
    out = []
    for cls, fast in ((NativePlantTwin, True), (NativePlantTwin, False), (PlantTwin, False)):
        plant = cls(cfg, seed=3, scenario=scenario, scenario_seed=11)
        plant.steps = periods_offset(dt)
        fw = NativeFirmware(plant, dt=dt, controller=kind, gains=gains, boot_seed=5)
        assert (fw._fast is not None) == (cls is NativePlantTwin)
        if not fast:
            fw._fast = None             # the Python period
        out.append(fw)
    return (*out, dt)


def _drive(devs, dt, periods):
    """Each device behind its own transport, the same host frames at the same times:
    yields (period, [bytes written by each])."""
    txs = [DeviceTransport(fw, Faults()) for fw in devs]
    for tx in txs:
        tx.start(0.0)
    seq = 0
    for k in range(periods):
        now = k * dt
        frames = []
        if k == 3:
            frames.append(pr.command(pr.ENABLE, seq))
        if k % 20 == 0:
            frames.append(pr.command(pr.HEARTBEAT, seq + 1))
        if k % 20 == 10:   # a sweeping setpoint, the device's time
            t = devs[0].t_us
            q = [0.3 * np.sin(2.0 * k * dt), -0.2 * np.sin(3.0 * k * dt)]
            qd = [0.6 * np.cos(2.0 * k * dt), -0.6 * np.cos(3.0 * k * dt)]
            frames.append(pr.set_point(seq + 2, t, q, qd))
        seq += 3
        out = []
        for tx in txs:
            for f in frames:
                tx.receive(f, now)
            tx.tick(now)
            out.append(tx.take(now))
        yield k, out


def _same(a, b) -> bool:
    a, b = np.asarray(a), np.asarray(b)
    return a.shape == b.shape and a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name,periods", [("two_axis_stabilised.yaml", 1600),
                                          ("two_axis.yaml", 500)])
def test_one_call_period_equals_the_python_period_bit_for_bit(name, periods):
    """Stabilised design (4 kHz, τ_g feed-forward from the decoded angle, 20-bit load
    encoder with noise and eccentricity, cable and cogging) and two_axis.yaml (1 kHz
    cascaded PI, motor-side encoder): wire bytes, plant state, voltage, current and the
    disturbance torque equal the Python period's over the native plant and over the NumPy
    twin, every period, with S2's torque on for most of the run."""
    fast, slow, numpy_twin, dt = _devices(name, lambda dt: int(round(1.0 / dt)) - 100)
    moved = 0
    for k, (a, b, c) in _drive((fast, slow, numpy_twin), dt, periods):
        assert a == b == c, k
        for fw in (slow, numpy_twin):
            for f in ("q", "qd", "theta", "omega", "current", "q_lo", "theta_lo"):
                assert _same(getattr(fast.plant.state, f), getattr(fw.plant.state, f)), (k, f)
            assert fast.plant.state.t == fw.plant.state.t
            assert _same(fast.plant.voltage, fw.plant.voltage), k
            assert _same(fast.plant.current, fw.plant.current), k
            assert _same(fast.plant.torque, fw.plant.torque), k
            assert _same(fast.v_cmd, fw.v_cmd), k
        moved += bool(np.any(fast.v_cmd != 0.0))
    assert fast.state == "enabled" and moved > periods // 2      # the loop really ran
    assert np.any(fast.plant.torque != 0.0)                      # and S2 pushed on it
    assert fast.plant.steps == slow.plant.steps == numpy_twin.plant.steps


def test_a_reset_mid_run_keeps_the_periods_equal():
    """A firmware reset (new Device box, a boot read of the encoder in Python) between
    one-call periods: the normal stream stays shared, so the runs stay equal."""
    fast, slow, _, dt = _devices("two_axis_stabilised.yaml", lambda dt: 0, scenario="none")
    for k, (a, b) in _drive((fast, slow), dt, 400):
        assert a == b, k
        if k == 200:
            fast.reboot()
            slow.reboot()
    assert _same(fast.plant.state.q, slow.plant.state.q)


def test_core_telemetry_passes_the_transport_unchanged_and_faults_still_apply():
    """Without a telemetry fault the transport writes the core's frame bytes (its sequence
    numbers are the transport's); with the clock frozen and NaN currents it decodes,
    edits and re-encodes them."""
    from gimbal_jax.firmware.native_plant import NativePlantTwin
    from gimbal_jax.firmware.virtual import NativeFirmware
    cfg = load_config(CONFIGS / "two_axis.yaml")
    fw = NativeFirmware(NativePlantTwin(cfg, seed=1), dt=1e-3)
    tx = DeviceTransport(fw, Faults(freeze_clock_after_s=0.05, nan_after_s=0.08))
    tx.start(0.0)
    dec = pr.FrameDecoder()
    seen = []
    for k in range(120):
        tx.tick(k * 1e-3)
        for f in dec.feed(tx.take(k * 1e-3), k * 1e-3):
            if f.msg_id == pr.TELEMETRY:
                seen.append((k, f.seq, pr.decode_payload(f)))
    seqs = [s for _, s, _ in seen]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))   # numbered without gaps
    t_us = {k: m["t_us"] for k, _, m in seen}
    assert t_us[40] < t_us[49] and t_us[60] == t_us[119] == t_us[50]   # frozen at 50 ms
    assert all(np.isfinite(m["current"]).all() for k, _, m in seen if k < 80)
    assert all(np.isnan(m["current"]).all() for k, _, m in seen if k >= 80)


def test_renumber_keeps_a_numbered_frame_and_re_encodes_another():
    frame = pr.set_point(7, 1234, [0.1, -0.2], [0.0, 0.5])
    assert pr.renumber(7, frame) is frame
    again = pr.renumber(8, frame)
    (f,) = pr.FrameDecoder().feed(again, 0.0)
    assert f.seq == 8 and f.payload == frame[pr.HEADER_SIZE:-2]
    tel = pr.telemetry(3, 9, 1000, pr.FLAG_GYRO, 0, 1, 2, [5, -6], [0.5, 0.25], [1.0, -1.0],
                       [0.125, 0.0])
    assert pr.telemetry(3, *pr.telemetry_args(tel)) == tel
