"""Hardware loop: device firmware, the host loop and the virtual gimbal over a real
pseudo-terminal (pyserial, no mocks), fault injection, link loss, CLI errors, report."""
from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import CONFIGS, assert_one_line_error
from gimbal_jax.config import load_config
from gimbal_jax.runtime import load_solver
from gimbal_jax.hil.planner import Planner
from gimbal_jax.hil.reference import simulate_reference
from gimbal_jax.hil import protocol as pr
from gimbal_jax.hil.device import DEFAULT_GAINS, Firmware
from gimbal_jax.twin.gimbal import KinematicPlant, PlantTwin

CONFIG = CONFIGS / "two_axis.yaml"


@pytest.fixture(scope="module")
def cfg():
    return load_config(CONFIG)


@pytest.fixture(scope="module")
def artifact(tmp_path_factory, cfg):
    """A hybrid-solver artifact in the export format, written with NumPy only (the
    JAX export costs ~15 s; its self-test vector set is left empty here)."""
    from gimbal_jax.config.solver import SolverParams
    from gimbal_jax.deploy.export import resolved_params
    from gimbal_jax.runtime.artifact import write_artifact
    from gimbal_jax.runtime.kinematics import chain_arrays_from_config

    n = cfg.gimbal.n_joints
    empty = {"selftest_targets": np.zeros((0, 3)), "selftest_q_prev": np.zeros((0, n)),
             "selftest_fk_q": np.zeros((0, n)), "selftest_fk_camera": np.zeros((0, 3)),
             "selftest_fk_los": np.zeros((0, 3)), "selftest_status": np.zeros(0, np.int32),
             "selftest_error": np.zeros(0)}
    path = tmp_path_factory.mktemp("hil") / "solver.npz"
    write_artifact(str(path), chain_arrays_from_config(cfg.gimbal), empty,
                   {"solver": resolved_params(SolverParams(), n)})
    return path


class Device:
    """``gimbal-jax virtual-device`` as a separate process on a pty."""

    def __init__(self, tmp_path, *args):
        self.link = str(tmp_path / "ttyGIMBAL")
        self.stats = str(tmp_path / "device.json")
        cmd = [sys.executable, "-m", "gimbal_jax.cli.main", "virtual-device", "--link",
               self.link, "--stats", self.stats, "--max-seconds", "60", *map(str, args)]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                     text=True)
        self.port = self.proc.stdout.readline().strip()
        assert self.port == self.link, self.proc.stderr.read()

    def stop(self) -> dict:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
        self.proc.wait(timeout=10)
        with open(self.stats) as fh:
            return json.load(fh)


def _hil(run_cli, port, solver, log, *extra):
    rc, out, err = run_cli(["hil", "--port", port, "--solver", solver, "--config", CONFIG,
                            "--log", log, "--json", *map(str, extra)])
    return rc, (json.loads(out) if out.strip() else None), err


def _log(path):
    lines = open(path).read().splitlines()
    return [json.loads(line) for line in lines]  # every line is one JSON record


# --------------------------------------------------------------------------- firmware

def test_default_gains_are_the_simulators():
    from gimbal_jax.sim.controller import default_gains

    g = default_gains(2)
    for k, v in DEFAULT_GAINS.items():
        np.testing.assert_allclose(np.asarray(getattr(g, k)), v)


def test_runtime_modules_do_not_import_jax():
    code = ("import sys, gimbal_jax.hil.protocol, gimbal_jax.hil.host, "
            "gimbal_jax.hil.device, gimbal_jax.hil.report, "
            "gimbal_jax.cli.hil; assert 'jax' not in sys.modules, 'jax imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


def _frame(data):
    (f,) = pr.FrameDecoder().feed(data)
    return f


def test_firmware_moves_only_after_enable_and_holds_on_watchdog(cfg):
    fw = Firmware(PlantTwin(cfg))
    fw.handle(_frame(pr.set_point(0, 0, [0.3, 0.2], [0.0, 0.0])))
    for _ in range(30):
        fw.handle(_frame(pr.command(pr.HEARTBEAT, 1)))
        out = fw.tick()
    assert fw.plant.q[0] == 0.0 and np.all(fw.v_cmd == 0.0)  # off (elevation may sag)
    assert not out[0][1][1] & pr.FLAG_ENABLED
    resp = fw.handle(_frame(pr.command(pr.ENABLE, 2)))
    assert resp[0][0] is pr.ack
    fw.handle(_frame(pr.set_point(3, fw.t_us, [0.3, 0.2], [0.0, 0.0])))
    faults = []
    for _ in range(160):                       # no heartbeat from here on
        faults += [a for b, a in fw.tick() if b is pr.fault]
    assert fw.plant.q[0] > 1e-3                # it moved once enabled
    assert faults and faults[0][0] == pr.FAULT_WATCHDOG and len(faults) == 1
    assert fw.hold and fw.flags & pr.FLAG_HOLD
    q_hold = fw.hold_q.copy()
    fw.handle(_frame(pr.set_point(4, fw.t_us, [0.5, 0.4], [0.0, 0.0])))
    for _ in range(20):
        fw.tick()
    assert np.allclose(fw.hold_q, q_hold)      # a setpoint does not release the hold
    resp = fw.handle(_frame(pr.set_point(5, fw.t_us, [float("nan"), 0.0], [0.0, 0.0])))
    assert resp[0][0] is pr.nack and resp[0][1][2] == pr.NACK_NOT_FINITE
    gains = {k: np.full(2, v) for k, v in DEFAULT_GAINS.items()}
    gains["kp_pos"] = np.array([20.0, 30.0])
    assert fw.handle(_frame(pr.set_gains(6, gains)))[0][0] is pr.ack
    np.testing.assert_allclose(fw.gains["kp_pos"], [20.0, 30.0])
    three = {k: np.full(3, v) for k, v in DEFAULT_GAINS.items()}
    assert fw.handle(_frame(pr.set_gains(7, three)))[0][0] is pr.nack
    assert fw.handle(pr.Frame(0x42, 8, b""))[0][1][2] == pr.NACK_UNKNOWN


def test_firmware_enforces_limits_itself(cfg):
    fw = Firmware(KinematicPlant(cfg))
    fw.handle(_frame(pr.command(pr.ENABLE, 0)))
    hi = fw.hi
    fw.handle(_frame(pr.set_point(1, fw.t_us, hi + 0.5, [5.0, 5.0])))
    for _ in range(30):
        fw.last_heartbeat = fw.t
        fw.tick()
    assert np.all(fw.plant.q <= hi + 1e-12) and fw.flags & pr.FLAG_AT_LIMIT
    assert fw.limit_clamps > 0


def test_firmware_detects_a_stuck_encoder(cfg):
    fw = Firmware(PlantTwin(cfg), stuck_encoder_after_s=0.02)
    fw.handle(_frame(pr.command(pr.ENABLE, 0)))
    fw.handle(_frame(pr.set_point(1, fw.t_us, [1.0, 0.0], [0.0, 0.0])))
    faults = []
    for _ in range(400):
        fw.last_heartbeat = fw.t
        faults += [a for b, a in fw.tick() if b is pr.fault]
        if faults:
            break
    assert faults and faults[0][0] == pr.FAULT_ENCODER
    assert not fw.enabled and np.all(fw.v_cmd == 0.0)


@pytest.mark.parametrize("seed", [1, 9, 14])
def test_every_intact_frame_survives_the_fault_model(cfg, seed):
    """Offline: the device's faulty byte stream (1 % corrupted frames, 0.5 % dropped
    bytes) fed in random chunks; every frame it counts as intact is decoded."""
    import random

    from gimbal_jax.hil.server import Faults, VirtualDevice

    dev = VirtualDevice(Firmware(KinematicPlant(cfg)), faults=Faults(0.01, 0.005, seed=seed))
    for i in range(3000):
        dev._send(pr.telemetry, (i, 17, 0, [i, -i], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), 0.0)
    stream = b"".join(q[1] for q in dev.queue)
    intact = {q[2] for q in dev.queue if q[2] is not None}
    dec, got, rng, i = pr.FrameDecoder(), set(), random.Random(seed), 0
    while i < len(stream):
        k = rng.randint(1, 300)
        got |= {f.seq for f in dec.feed(stream[i:i + k])}
        i += k
    got |= {f.seq for f in dec.feed(bytes(pr.MAX_FRAME))}
    assert dev.stats.dropped_bytes > 0 and dev.stats.corrupted_frames > 0
    assert intact and intact <= got
    assert dec.crc_errors > 0


def test_planner_clamps_limits_and_slew(artifact):
    solver = load_solver(artifact)
    pl = Planner(solver, 0, 50.0, max_slew=1.0, margin=1e-4)
    q, ff = pl.plan(0.0, np.zeros(2))
    assert np.all(np.abs(q) <= 1.0 / 50.0 + 1e-12) and pl.in_limits(q, ff)
    pl.q_cmd = solver.chain["limits"][:, 1] - 1e-5
    pl.q_ik = pl.q_cmd
    pl.solver = type("S", (), {"solve": lambda self, t, qp: (qp + 10.0, None),
                               "chain": solver.chain})()
    q, ff = pl.plan(0.1, pl.q_cmd)
    assert np.all(q <= solver.chain["limits"][:, 1]) and np.all(ff <= 0.0)


# --------------------------------------------------------------------------- over a pty

def test_end_to_end_circular_through_a_pty(tmp_path, run_cli, artifact, cfg):
    dev = Device(tmp_path)
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--trajectory", "circular",
                          "--duration", "1.0")
    finally:
        stats = dev.stop()
    assert rc == 0, err
    assert s["stopped"] == "completed"
    assert s["out_of_limit_commands"] == 0 and s["crc_errors"] == 0
    assert s["sequence_gaps"] == 0 and s["faults"] == 0
    assert s["tracking_samples"] >= 990      # device time 1.0 s at 1 kHz
    recs = _log(log)
    assert recs[0]["type"] == "header" and recs[0]["units"]["q"] == "rad"
    assert recs[-1]["type"] == "summary"
    assert sum(r["type"] == "telemetry" for r in recs) == s["telemetry_samples"]
    assert any(r["type"] == "event" and r["kind"] == "motors_disabled" for r in recs)
    # the same scenario in the simulator (plant twin + controller, ideal link)
    ref = simulate_reference(load_solver(artifact), Firmware(PlantTwin(cfg)), "circular",
                                 1.0)
    sim, hw = ref["los_error_deg"]["mean"], s["los_error_deg"]["mean"]
    # stated bound: the hardware loop's mean LOS error within 0.05 deg of the simulator's
    assert abs(hw - sim) < 0.05, (hw, sim)
    assert stats["telemetry_sent"] >= s["telemetry_samples"]
    # the report reads the log
    from gimbal_jax.hil.report import build_report
    rep, md = build_report(log, simulate=False)
    assert rep["los_error_deg"]["n"] == s["tracking_samples"]
    for head in ("Tracking error", "Loop rate", "Latency", "Faults"):
        assert head in md
    twice = tmp_path / "twice.log"                  # append-only: the report reads the last run
    twice.write_text(open(log).read() * 2)
    assert build_report(str(twice), simulate=False)[0]["los_error_deg"] == rep["los_error_deg"]
    rc, out, err = run_cli(["hil-report", log, "--no-sim", "--out", tmp_path / "rep.md"])
    assert rc == 0, err
    assert (tmp_path / "rep_error.png").stat().st_size > 0
    assert "rep_latency.png" in (tmp_path / "rep.md").read_text()
    # `gimbal-jax report LOG` (issue 13's name) is the same report
    rc, out, err = run_cli(["report", log, "--no-sim", "--json"])
    assert rc == 0, err
    assert json.loads(out)["los_error_deg"] == json.loads(json.dumps(rep["los_error_deg"]))


def test_fault_injection_keeps_tracking_and_loses_no_valid_sample(tmp_path, run_cli,
                                                                  artifact):
    dev = Device(tmp_path, "--plant", "kinematic", "--corrupt-rate", "0.01", "--drop-rate",
                 "0.005", "--jitter-ms", "2", "--seed", "3")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "1.5")
    finally:
        stats = dev.stop()
    assert rc == 0, err
    assert s["out_of_limit_commands"] == 0
    assert s["crc_errors"] > 0 and s["resyncs"] > 0 and s["sequence_gaps"] > 0
    assert stats["corrupted_frames"] > 0 and stats["dropped_bytes"] > 0
    assert s["los_error_deg"]["p95"] < 0.5          # still tracking
    recs = _log(log)
    logged = {r["seq"] for r in recs if r["type"] == "telemetry"}
    first, last = min(logged), max(logged)
    intact = {q for a, b in stats["intact_telemetry_runs"] for q in range(a, b + 1)
              if first <= q <= last}
    assert intact and intact <= logged              # every CRC-valid sample is in the log
    assert all(r["type"] != "command" or r["kind"] != "set_point"
               or all(lo <= q <= hi for q, (lo, hi) in zip(r["q"], recs[0]["joint_limits_rad"]))
               for r in recs)


def test_port_that_vanishes_and_returns(tmp_path, run_cli, artifact):
    dev = Device(tmp_path, "--plant", "kinematic", "--disconnect-after", "1.8",
                 "--reconnect-after", "0.6")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "2.5")
    finally:
        stats = dev.stop()
    assert rc == 0, err
    assert stats["disconnects"] == 1 and s["reconnects"] == 1
    assert s["stopped"] == "completed" and s["out_of_limit_commands"] == 0
    kinds = [r["kind"] for r in _log(log) if r["type"] == "event"]
    i = kinds.index("link_lost")
    assert kinds[i + 1] == "motors_disabled" and "reconnected" in kinds[i:]


def test_port_that_does_not_return_exits_2(tmp_path, run_cli, artifact):
    dev = Device(tmp_path, "--plant", "kinematic", "--disconnect-after", "1.0")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "5",
                          "--reconnect-timeout", "0.5")
    finally:
        dev.stop()
    assert_one_line_error(rc, err, "did not come back")
    assert "motors disabled" in err
    recs = _log(log)
    assert recs[-1]["type"] == "summary" and recs[-1]["reconnects"] == 0
    assert any(r["type"] == "event" and r["kind"] == "motors_disabled" for r in recs)


def test_stuck_encoder_stops_the_loop(tmp_path, run_cli, artifact):
    dev = Device(tmp_path, "--stuck-encoder-after", "0")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "3")
    finally:
        dev.stop()
    assert_one_line_error(rc, err, "device fault: encoder stuck")
    assert s["faults"] == 1 and s["fault_kinds"] == {"encoder stuck": 1}
    recs = _log(log)
    assert [r for r in recs if r["type"] == "command"][-1]["kind"] == "disable"


def test_device_that_stops_answering_exits_2(tmp_path, run_cli, artifact):
    dev = Device(tmp_path, "--plant", "kinematic")
    log = str(tmp_path / "hil.log")
    freeze = threading.Timer(1.0, dev.proc.send_signal, (signal.SIGSTOP,))
    freeze.start()
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "10",
                          "--reconnect-timeout", "0.5")
    finally:
        freeze.cancel()
        dev.proc.send_signal(signal.SIGCONT)
        dev.stop()
    assert_one_line_error(rc, err, "stopped answering", "did not come back", "motors disabled")
    kinds = [r["kind"] for r in _log(log) if r["type"] == "event"]
    assert kinds[kinds.index("link_lost") + 1] == "motors_disabled"


def test_silent_device_exits_2(tmp_path, run_cli, artifact):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = f"socket://127.0.0.1:{srv.getsockname()[1]}"
    try:
        rc, _, err = _hil(run_cli, port, artifact, str(tmp_path / "x.log"), "--duration", "1")
    finally:
        srv.close()
    assert_one_line_error(rc, err, "no telemetry")


def test_ctrl_c_leaves_a_readable_log_and_disables(tmp_path, artifact):
    dev = Device(tmp_path, "--plant", "kinematic")
    log = str(tmp_path / "hil.log")
    try:
        host = subprocess.Popen([sys.executable, "-m", "gimbal_jax.cli.main", "hil", "--port",
                                 dev.port, "--solver", str(artifact), "--config", str(CONFIG),
                                 "--duration", "30", "--log", log],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                # a user's Ctrl-C reaches a foreground process with SIGINT at
                                # its default; a suite run as a background job (bash ignores
                                # SIGINT there) would hand the host SIG_IGN
                                preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
        # interrupt once the loop runs (its log has records), not after a fixed time: a
        # loaded machine can take longer than that to start the interpreter
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and host.poll() is None and not (
                os.path.exists(log) and os.path.getsize(log) > 200):
            time.sleep(0.1)
        time.sleep(0.5)
        host.send_signal(signal.SIGINT)
        _, err = host.communicate(timeout=30)
    finally:
        dev.stop()
    assert host.returncode == 130 and "Traceback" not in err
    recs = _log(log)
    assert recs[-1]["type"] == "summary" and recs[-1]["stopped"] == "interrupted"
    assert any(r["type"] == "command" and r["kind"] == "disable" for r in recs[-5:])


# --------------------------------------------------------------------------- CLI errors

@pytest.mark.parametrize("extra,fragment", [
    (["--duration", "nan"], "--duration"), (["--duration", "inf"], "--duration"),
    (["--duration", "-1"], "--duration"), (["--duration", "1e12"], "--duration"),
    (["--ik-rate", "nan"], "--ik-rate"), (["--ik-rate", "0"], "--ik-rate"),
    (["--ik-rate", "1e9"], "--ik-rate"), (["--trajectory", "circle"], "did you mean"),
])
def test_cli_bad_numbers_and_names(run_cli, artifact, extra, fragment):
    rc, _, err = run_cli(["hil", "--port", "/dev/null-none", "--solver", artifact, *extra])
    assert_one_line_error(rc, err, fragment)


def test_cli_bad_port_and_missing_artifact(tmp_path, run_cli, artifact):
    rc, _, err = run_cli(["hil", "--port", str(tmp_path / "ttyNONE"), "--solver", artifact])
    assert_one_line_error(rc, err, "cannot open port")
    rc, _, err = run_cli(["hil", "--port", "x", "--solver", tmp_path / "none.npz"])
    assert_one_line_error(rc, err, "not found")
    rc, _, err = run_cli(["virtual-device", "--speed", "nan"])
    assert_one_line_error(rc, err, "--speed")
    rc, _, err = run_cli(["hil-report", tmp_path / "none.log"])
    assert_one_line_error(rc, err, "no such log")
