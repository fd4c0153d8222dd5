"""On-board IK (SET_TARGET, docs/protocol.md "On-board IK"): the golden vectors' NACKs, the
Python device (hil/device.py with the NumPy runtime solver) and the C++ core (core/gjx_device
with the C++ hybrid of the same artifact) answering the same SET_TARGET frames with the same
setpoints to float32 round-off, and a loopback run of the host loop with the device solving
against the host-solving run."""
from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import CONFIGS
from gimbal_jax.hil import protocol as pr
from gimbal_jax.hil import spec

GOLDEN = json.loads(spec.GOLDEN.read_text(encoding="utf-8"))


@pytest.fixture(scope="module")
def cfg(two_axis_cfg):
    return two_axis_cfg


@pytest.fixture(scope="module")
def artifact(two_axis_numpy_artifact):
    return two_axis_numpy_artifact


def _solver(artifact):
    from gimbal_jax.runtime import load_solver
    return load_solver(artifact)


def _firmware(cfg, solver=None, q0=None):
    from gimbal_jax.hil.device import Firmware
    from gimbal_jax.twin.gimbal import KinematicPlant
    return Firmware(KinematicPlant(cfg, q0=q0), boot_seed=3, solver=solver)


def _nacks(out):
    return [args for builder, args in out if builder is pr.nack]


def _golden(name_part):
    (v,) = [v for v in GOLDEN["frames"]
            if v["message"] == "SET_TARGET" and name_part in v["name"]]
    return v


# --------------------------------------------------------------------------- Python device

def test_set_target_without_a_solver_is_unknown_and_not_advertised(cfg):
    fw = _firmware(cfg)
    assert not fw.info_args()[0]["supported"] >> pr.SET_TARGET & 1
    fw.receive(pr.command(pr.ENABLE, 1))
    for data in (pr.set_target(2, fw.t_us, [10, 0, 1]), pr.encode_frame(pr.SET_TARGET, 3, b"x")):
        (nack,) = _nacks(fw.receive(data))
        assert nack[2] == pr.NACK_UNKNOWN


def test_bad_set_target_payloads_get_the_stated_nack(cfg, artifact):
    fw = _firmware(cfg, _solver(artifact))
    assert fw.info_args()[0]["supported"] >> pr.SET_TARGET & 1
    v = _golden("NaN")
    assert _nacks(fw.receive(bytes.fromhex(v["hex"]))) == [
        (pr.SET_TARGET, v["seq"], pr.NACK_NOT_FINITE)]      # NaN: before the state
    fw.receive(pr.command(pr.ENABLE, 1))
    cases = [(bytes.fromhex(v["hex"]), pr.NACK_NOT_FINITE),
             (bytes.fromhex(_golden("zero vector")["hex"]), pr.NACK_BAD_PAYLOAD),
             (pr.set_target(20, fw.t_us, [0.0, 0.0, 0.0], kind=pr.TARGET_POINT),
              pr.NACK_BAD_PAYLOAD),
             (pr.set_target(21, fw.t_us, [1e30, 1e30, 0.0]), pr.NACK_BAD_PAYLOAD),  # |v|² inf
             (pr.set_target(22, fw.t_us, [10, 0, 1], kind=2), pr.NACK_BAD_PAYLOAD),
             (pr.set_target(23, fw.t_us, [10, 0, 1], [np.inf, 0, 0]), pr.NACK_NOT_FINITE),
             (pr.encode_frame(pr.SET_TARGET, 24, pr.set_target(0, 0, [1, 0, 0])[8:-3]),
              pr.NACK_BAD_PAYLOAD),                                        # 28 bytes, not 29
             (pr.set_target(25, fw.t_us + 200_000, [10, 0, 1]), pr.NACK_STALE)]
    for data, reason in cases:
        (nack,) = _nacks(fw.receive(data))
        assert nack[2] == reason, (data.hex(), nack, reason)
    assert fw.sp is None and fw.sp_seq == 0                   # nothing applied
    fw.receive(pr.command(pr.DISABLE, 30))
    (nack,) = _nacks(fw.receive(pr.set_target(31, fw.t_us, [10, 0, 1])))
    assert nack[2] == pr.NACK_NOT_ENABLED


def test_a_target_is_solved_and_followed_as_its_setpoint(cfg, artifact):
    fw = _firmware(cfg, _solver(artifact))
    fw.receive(pr.command(pr.ENABLE, 1))
    p = np.array([10.0, 1.0, 2.0])
    assert fw.receive(pr.set_target(2, fw.t_us, p, [0.0, 1.0, 0.0])) == []
    t_sp, q, qd = fw.sp
    ref = _solver(artifact)
    q_ref, info = ref.solve(p, fw.hold_q)
    assert fw.sp_seq == 2 and info.status == 0
    assert np.allclose(q, q_ref, atol=1e-6)
    q2, _ = ref.solve(p + [0.0, 1.0 * 0.002, 0.0], q_ref)
    assert np.allclose(qd, (q2 - q_ref) / 0.002, atol=2e-3)
    # a direction is the point DIRECTION_M along it
    fw.receive(pr.set_target(3, fw.t_us, p / 7.0, kind=pr.TARGET_DIRECTION))
    d = pr.DIRECTION_M * p / np.linalg.norm(p)
    assert np.allclose(fw.sp[1], ref.solve(d, q)[0], atol=1e-5)
    tel = fw.tick()[-1][1]
    assert tel[4] == 3                                          # sp_seq echoed


def test_an_unsolved_target_is_nacked_and_nothing_applied(cfg, artifact, monkeypatch):
    from gimbal_jax.status import Status
    fw = _firmware(cfg, _solver(artifact))
    fw.receive(pr.command(pr.ENABLE, 1))
    real = fw.solver.solve
    monkeypatch.setattr(fw.solver, "solve", lambda t, q: (
        real(t, q)[0], real(t, q)[1]._replace(status=int(Status.NOT_CONVERGED))))
    (nack,) = _nacks(fw.receive(pr.set_target(2, fw.t_us, [10, 0, 1])))
    assert nack == (pr.SET_TARGET, 2, pr.NACK_NOT_SOLVED)
    assert fw.sp is None and fw.not_solved == 1


# --------------------------------------------------------------------------- the C++ core

@pytest.fixture(scope="module")
def core():
    from gimbal_jax.firmware import native
    if native.compiler() is None:
        pytest.skip("no g++ (Debian package g++) to build the firmware core")
    return native.NativeCore(native.build_library())


def _native_pair(core, cfg, artifact, q0):
    """The Python device and the core's, each with its solver of ``artifact``."""
    from gimbal_jax.firmware import native
    from gimbal_jax.firmware.onboard import native_solver
    from gimbal_jax.firmware.virtual import config_for_plant

    fw = _firmware(cfg, _solver(artifact), q0)
    counts, _ = fw._read_encoder()
    dev = native.NativeDevice(core, config_for_plant(fw.plant, fw.dt), fw.boot_id,
                              native.sensors(counts, fw.plant.qd, fw.plant.current))
    dev.set_solver(native_solver(artifact, core))
    return fw, dev


def test_python_device_and_native_core_solve_the_same_setpoints(core, cfg, artifact):
    """The same SET_TARGET frames (the circular trajectory's points and velocities at
    50 Hz, a direction, and bad payloads) into both devices over the same sensor readings:
    the same answers byte for byte (NACKs, the INFO's supported bits), the same
    references every period to float32 round-off."""
    from gimbal_jax.firmware import native
    from gimbal_jax.hil.planner import target_point

    q0 = _solver(artifact).solve(target_point(1, 0.0), np.zeros(2))[0]
    fw, dev = _native_pair(core, cfg, artifact, q0)
    seq, errs = [0], []

    def answers(frames):
        out = []
        for f in frames:
            (fr,) = pr.FrameDecoder().feed(f)
            m = pr.decode_payload(fr)
            out.append((fr.msg_id, m["supported"]) if fr.msg_id == pr.INFO else
                       (fr.msg_id, fr.payload))
        return out

    def both(data):
        py = [b(seq[0] + k, *a) for k, (b, a) in enumerate(fw.receive(data))]
        seq[0] += len(py)
        assert answers(py) == answers([f for _, f in dev.receive(data)]), data.hex()

    def tick():
        counts, _ = fw._read_encoder()
        dev.control(native.sensors(counts, fw.plant.qd, fw.plant.current))
        seq[0] += len(fw.tick())
        dev.finish(native.sensors(fw.counts_now, fw.plant.qd, fw.plant.current))
        errs.append(np.max(np.abs(dev.reference() - refs[-1])))

    refs = []
    step = fw.plant.step
    fw.plant.step = lambda v, dt: (refs.append(np.array(fw.plant.ref)), step(v, dt))[1]
    both(pr.hello(0))
    both(pr.command(pr.ENABLE, 1))
    for k in range(60):
        t = k * 0.02
        p = target_point(1, t)
        v = (target_point(1, t + 0.002) - p) / 0.002
        data = pr.set_target(2 + k, fw.t_us, p, v) if k != 30 else \
            pr.set_target(2 + k, fw.t_us, p / 3.0, v / 3.0, kind=pr.TARGET_DIRECTION)
        both(pr.command(pr.HEARTBEAT, 400 + k))
        both(data)
        if k % 10 == 5:     # bad payloads between the good ones: same NACK, nothing applied
            both(pr.set_target(100 + k, fw.t_us, [0.0, 0.0, 0.0]))
            both(pr.set_target(200 + k, fw.t_us, [np.nan, 0.0, 1.0]))
            both(pr.encode_frame(pr.SET_TARGET, 300 + k, data[8:-3]))
        for _ in range(20):
            tick()
    st = dev.ik_stats()
    assert st["solves"] == fw.solves == 120 and st["not_solved"] == fw.not_solved == 0
    print(f"max |reference C++ - Python| = {max(errs):.3g} rad")
    assert max(errs) < 1e-5, max(errs)       # rad; float32 solver vs the float64 runtime


# --------------------------------------------------------------------------- the host loop

def _loop(cfg, artifact, onboard, firmware, core=None, duration=1.0):
    """One loopback run of the host loop (hil/loopback.py), the gimbal at the start pose;
    the device has its solver, the host sends SET_TARGET (``onboard``) or SET_POINT."""
    from gimbal_jax.components.plant_arrays import encoder_decoding
    from gimbal_jax.hil.host import HilOptions, run_hil
    from gimbal_jax.hil.loopback import LoopbackLink
    from gimbal_jax.hil.planner import Planner
    from gimbal_jax.twin.gimbal import KinematicPlant

    host_solver = _solver(artifact)
    q0 = Planner(host_solver, 1, 50.0, 3.0, 1e-4).ik(0.0, np.zeros(2))
    plant = KinematicPlant(cfg, q0=q0)
    if firmware == "native":
        from gimbal_jax.firmware.onboard import native_solver
        from gimbal_jax.firmware.virtual import NativeFirmware
        fw = NativeFirmware(plant, boot_seed=7, library=core.path,
                            solver=native_solver(artifact, core))
    else:
        fw = _firmware(cfg, _solver(artifact), q0)
    o = HilOptions(port="loopback", duration_s=duration, settle_s=0.05, onboard_ik=onboard)
    summary, error = run_hil(o, host_solver, encoder_decoding(cfg), link=LoopbackLink(o, fw))
    assert error is None and summary["stopped"] == "completed", (error, summary["stopped"])
    return summary, fw


@pytest.mark.parametrize("firmware", ["python", "native"])
def test_loopback_run_with_onboard_ik_tracks_like_the_host_solving_run(cfg, artifact,
                                                                        firmware, request):
    core = request.getfixturevalue("core") if firmware == "native" else None
    host, _ = _loop(cfg, artifact, False, firmware, core)
    board, fw = _loop(cfg, artifact, True, firmware, core)
    # one SET_TARGET per IK grid point t_k = k / 50 Hz, k = 0 … 50 (each planned a setpoint
    # lead before it is due, hil/host.py track: the one at t = 1 s too)
    assert host["targets"] == 0 and board["targets"] == 51 and board["nacks"] == 0
    solves = fw.dev.ik_stats()["solves"] if firmware == "native" else fw.solves
    assert solves == 2 * board["targets"]
    a, b = host["los_error_deg"]["mean"], board["los_error_deg"]["mean"]
    assert abs(b - a) <= 0.01 * a + 1e-4, (a, b)            # deg: the same loop, within 1 %
    assert board["round_trip_ms"]["p50"] is not None         # SET_TARGET echoed in sp_seq


def test_host_refuses_onboard_ik_with_a_device_that_does_not_advertise_it(cfg, artifact):
    from gimbal_jax.components.plant_arrays import encoder_decoding
    from gimbal_jax.hil.host import HilOptions, run_hil
    from gimbal_jax.hil.loopback import LoopbackLink

    o = HilOptions(port="loopback", duration_s=0.2, settle_s=0.05, onboard_ik=True)
    summary, error = run_hil(o, _solver(artifact), encoder_decoding(cfg),
                             link=LoopbackLink(o, _firmware(cfg)))
    assert error is not None and "SET_TARGET" in str(error)
    assert summary["disable_confirmed"] is True and summary["targets"] == 0


def test_core_constants_are_the_protocol_s():
    import os
    import re

    from gimbal_jax.firmware import CORE_DIR
    from gimbal_jax.hil import timing as T
    dev = open(os.path.join(CORE_DIR, "gjx_device.hpp")).read()
    proto = open(os.path.join(CORE_DIR, "gjx_protocol.hpp")).read()
    assert float(re.search(r"kFfStepS = ([\d.e+-]+)f", dev).group(1)) == T.FF_STEP_S
    assert float(re.search(r"kDirectionM = ([\d.e+-]+)f", proto).group(1)) == pr.DIRECTION_M
    for name in ("SET_TARGET", "NACK_NOT_SOLVED", "TARGET_POINT", "TARGET_DIRECTION"):
        assert int(re.search(rf"\b{name} = (\d+)", proto).group(1)) == getattr(pr, name)


# --------------------------------------------------------------------------- the Teensy tree

def test_firmware_tree_with_a_solver_builds_the_sketch_with_onboard_ik(cfg, artifact, tmp_path):
    """`gimbal-jax firmware --solver`: the exported solver lands in the sketch's src/, the
    sketch (against the stub Teensy headers of test_firmware) compiles for the M7 with
    GJX_ONBOARD_IK on, and with -DGJX_ONBOARD_IK=0; the tree's C++ builds on the host with
    warnings as errors. A tree without --solver has none of the solver's files."""
    import os
    import subprocess

    from test_firmware import _BOARD_STUBS, ARM_FLAGS, _need
    from gimbal_jax.cli.main import main
    from gimbal_jax.firmware import COMMON_FLAGS, native

    cfg_path = str(CONFIGS / "two_axis.yaml")
    out = str(tmp_path / "fw")
    assert main(["firmware", out, "--config", cfg_path, "--solver", artifact]) == 0
    sk = os.path.join(out, "gjx_firmware")
    src = os.path.join(sk, "src")
    assert {"gjx_solver.cpp", "gjx_solver.hpp", "gjx_solver_config.hpp",
            "gjx_solver_selftest.hpp"} <= set(os.listdir(src))
    assert "on-board IK: the hybrid of solver.npz" in open(os.path.join(out, "MANIFEST.txt")).read()
    plain = str(tmp_path / "plain")
    assert main(["firmware", plain, "--config", cfg_path]) == 0
    assert not any(f.startswith("gjx_solver") for f in os.listdir(os.path.join(
        plain, "gjx_firmware", "src")))
    if native.compiler() is not None:
        files = [os.path.join(src, f) for f in os.listdir(src) if f.endswith(".cpp")] + [
            os.path.join(src, "core", f) for f in os.listdir(os.path.join(src, "core"))
            if f.endswith(".cpp")]
        r = subprocess.run([native.compiler(), *COMMON_FLAGS, "-I", src, "-fsyntax-only",
                            *files], capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, r.stderr
    _need("arm-none-eabi-g++", "gcc-arm-none-eabi")
    for name, text in _BOARD_STUBS.items():
        (tmp_path / name).write_text(text)
    ino = tmp_path / "gjx_firmware_ino.cpp"
    ino.write_text('#include <Arduino.h>\n#line 1 "gjx_firmware.ino"\n'
                   + open(os.path.join(sk, "gjx_firmware.ino")).read())
    for extra in ([], ["-DGJX_ONBOARD_IK=0"]):
        r = subprocess.run(["arm-none-eabi-g++", *COMMON_FLAGS, *ARM_FLAGS, *extra,
                            "-I", str(tmp_path), "-I", sk, "-fsyntax-only", str(ino)],
                           capture_output=True, text=True)
        assert r.returncode == 0 and not r.stderr, (extra, r.stderr)


def test_cli_hil_onboard_ik_against_virtual_device_native_over_a_pty(core, artifact, tmp_path,
                                                                      run_cli):
    """`gimbal-jax virtual-device --firmware native --solver ART` on a pty and `gimbal-jax
    hil --onboard-ik`: the loop runs with the C++ core solving every target on board."""
    import signal

    from test_firmware import _native_device

    proc, port, stats = _native_device(tmp_path, "--plant", "kinematic", "--solver", artifact)
    try:
        rc, out, err = run_cli(["hil", "--port", port, "--solver", artifact, "--config",
                                str(CONFIGS / "two_axis.yaml"), "--duration", "1.0",
                                "--onboard-ik", "--json"])
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
    assert rc == 0, err
    s = json.loads(out)
    assert s["stopped"] == "completed" and s["disable_confirmed"] is True and s["onboard_ik"]
    assert s["targets"] >= 40 and s["nacks"] == 0 and s["faults"] == 0, s
    assert s["los_error_deg"]["mean"] < 0.1, s["los_error_deg"]        # deg
