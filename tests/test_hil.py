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

from conftest import CONFIGS, assert_one_line_error, write_numpy_artifact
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
    path = write_numpy_artifact(tmp_path_factory.mktemp("hil") / "solver.npz", cfg.gimbal)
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


@pytest.mark.parametrize("name", ["two_axis.yaml", "two_axis_stabilised.yaml"])
def test_the_device_gains_are_simulates(name):
    """twin/gimbal.py controller_gains (NumPy, what the virtual device runs and the host
    sends) equals sim/controller.py controller_from_config (what simulate runs)."""
    from gimbal_jax.model.plant import plant_model_from_config
    from gimbal_jax.sim.controller import controller_from_config
    from gimbal_jax.twin.gimbal import controller_gains

    c = load_config(CONFIGS / name)
    kind, g = controller_gains(c)
    ref = controller_from_config(c, plant_model_from_config(c), 1.0 / c.hardware.control_rate_hz)
    assert kind == ref.kind and set(g) == set(ref.gains._fields)
    for k, v in g.items():
        np.testing.assert_allclose(v, np.asarray(getattr(ref.gains, k)), rtol=1e-5, err_msg=k)


def test_the_report_names_each_difference_from_simulate():
    from gimbal_jax.hil.report import differences

    c = load_config(CONFIGS / "two_axis_stabilised.yaml")
    d = differences({"options": {"ik_rate_hz": 50.0, "settle_s": 0.2}}, c)
    heads = [x.split(":")[0] for x in d]
    assert heads == ["plant", "setpoint predictor", "timing", "start", "measure", "sensors",
                     "disturbance", "rate"]
    assert "'constant_acceleration'" in d[1] and "4000 Hz" in d[-1]


def test_the_stabilised_controller_runs_on_the_device():
    """The stabilised design's firmware: INFO advertises it, its SET_GAINS set (in parts)
    is acknowledged and applied, the cascaded PI's is NACK unsupported, and it drives
    the plant twin towards a setpoint at the config's 4 kHz."""
    from gimbal_jax.twin.gimbal import controller_gains

    c = load_config(CONFIGS / "two_axis_stabilised.yaml")
    kind, g = controller_gains(c)
    fw = Firmware(PlantTwin(c), dt=1.0 / c.hardware.control_rate_hz, gains=g, controller=kind)
    assert fw.info_args()[0]["controllers"] == 1 << pr.CONTROLLER_STABILISED
    assert fw.info_args()[0]["control_rate_hz"] == 4000
    g2 = {k: v * (1.1 if k == "kp_pos" else 1.0) for k, v in g.items()}
    parts = pr.set_gains_parts(10, g2, pr.CONTROLLER_STABILISED)
    assert len(parts) >= 2
    replies = [fw.handle(_frame(p))[0][0] for p in parts]
    assert all(r is pr.ack for r in replies)
    np.testing.assert_allclose(fw.gains["kp_pos"], g["kp_pos"] * 1.1, rtol=1e-6)
    pi = pr.set_gains_parts(20, {k: np.full(2, v) for k, v in DEFAULT_GAINS.items()})
    assert fw.handle(_frame(pi[0]))[0][1][2] == pr.NACK_UNSUPPORTED
    fw.handle(_frame(pr.command(pr.ENABLE, 30)))
    goal = np.array([0.02, -0.01])
    fw.sp = (fw.t, goal, np.zeros(2))
    for _ in range(400):                                # 0.1 s
        fw.last_heartbeat = fw.t
        fw.tick()
    assert np.all(np.abs(fw.plant.q - goal) < 0.2 * np.abs(goal)), fw.plant.q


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
    assert not fw.flags & pr.FLAG_ENABLED and out[-1][0] is pr.telemetry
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

    from gimbal_jax.hil.transport import DeviceTransport, Faults

    tx = DeviceTransport(Firmware(KinematicPlant(cfg)), Faults(0.01, 0.005, seed=seed))
    tx.start(0.0)
    stream = b""
    for i in range(3000):
        tx._send(pr.telemetry, (7, i, 17, 0, 0, 0, [i, -i], [0.0, 0.0], [0.0, 0.0],
                                [0.0, 0.0]), 0.0)
        stream += tx.take(0.0)
    intact = {q for a, b in tx.stats.intact_telemetry_runs for q in range(a, b + 1)}
    dec, got, rng, i = pr.FrameDecoder(), set(), random.Random(seed), 0
    while i < len(stream):
        k = rng.randint(1, 300)
        got |= {f.seq for f in dec.feed(stream[i:i + k])}
        i += k
    got |= {f.seq for f in dec.feed(bytes(pr.MAX_FRAME))}
    assert tx.stats.dropped_bytes > 0 and tx.stats.corrupted_frames > 0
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
    # the DISABLE on a vanishing port cannot be confirmed (and says so); the new session
    # confirms one before it re-enables
    assert kinds[i + 1] == "disable_unconfirmed" and "reconnected" in kinds[i:]
    assert "motors_disabled" in kinds[i:kinds.index("reconnected")]
    assert s["disable_confirmed"] is True


def test_port_that_does_not_return_exits_2(tmp_path, run_cli, artifact):
    dev = Device(tmp_path, "--plant", "kinematic", "--disconnect-after", "1.0")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "5",
                          "--reconnect-timeout", "0.5")
    finally:
        dev.stop()
    assert_one_line_error(rc, err, "did not come back", "DISABLE not confirmed")
    assert "motors disabled" not in err         # said only when acknowledged
    recs = _log(log)
    assert recs[-1]["type"] == "summary" and recs[-1]["reconnects"] == 0
    assert recs[-1]["disable_confirmed"] is False
    assert [r["kind"] for r in recs if r["type"] == "event"][-1] == "disable_unconfirmed"


def test_stuck_encoder_stops_the_loop(tmp_path, run_cli, artifact):
    dev = Device(tmp_path, "--stuck-encoder-after", "0")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "3")
    finally:
        dev.stop()
    assert_one_line_error(rc, err, "device fault: encoder stuck", "motors disabled")
    assert s["faults"] == 1 and s["fault_kinds"] == {"encoder stuck": 1}
    recs = _log(log)
    assert [r["kind"] for r in recs if r["type"] == "command"
            and r["kind"] != "heartbeat"][-1] == "disable"
    assert [r["kind"] for r in recs if r["type"] == "event"][-1] == "motors_disabled"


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
    assert_one_line_error(rc, err, "stopped answering", "did not come back",
                          "DISABLE not confirmed")
    kinds = [r["kind"] for r in _log(log) if r["type"] == "event"]
    assert kinds[kinds.index("link_lost") + 1] == "disable_unconfirmed"


def test_silent_device_exits_2(tmp_path, run_cli, artifact):
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(1)
    port = f"socket://127.0.0.1:{srv.getsockname()[1]}"
    try:
        rc, _, err = _hil(run_cli, port, artifact, str(tmp_path / "x.log"), "--duration", "1")
    finally:
        srv.close()
    assert_one_line_error(rc, err, "no INFO answer", "is a gimbal on that port")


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
    assert host.returncode == 130 and "Traceback" not in err, err
    recs = _log(log)
    assert recs[-1]["type"] == "summary" and recs[-1]["stopped"] == "interrupted"
    assert recs[-1]["disable_confirmed"] is True
    assert [r["kind"] for r in recs if r["type"] == "command"
            and r["kind"] != "heartbeat"][-1] == "disable"
    assert [r["kind"] for r in recs if r["type"] == "event"][-1] == "motors_disabled"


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


# --------------------------------------------------------------------------- issue 25
# The nine findings of issue 25, each reproduced against the virtual device — in
# process (hil/loopback.py: the firmware behind a simulated clock, cheap and
# deterministic) unless the link itself matters (a pty) — with its defined outcome.

from gimbal_jax.hil import device as dv
from gimbal_jax.hil import timing as TM
from gimbal_jax.hil.host import DeviceFault, DisableNotConfirmed, HilOptions, run_hil
from gimbal_jax.hil.link import LinkFault
from gimbal_jax.hil.loopback import LoopbackLink
from gimbal_jax.hil.transport import DeviceTransport, Faults


@pytest.fixture(scope="module")
def solver(artifact):
    return load_solver(artifact)


def _loop(tmp_path, cfg, solver, faults=None, plant=None, duration=0.4, **opts):
    """One host run against the in-process device, the gimbal already at the start
    pose (homing is then 0.1 s).  Returns (summary, error, log records, link)."""
    from gimbal_jax.components.plant_arrays import encoder_decoding

    if plant is None:
        q0 = Planner(solver, 1, 50.0, 3.0, 1e-4).ik(0.0, np.zeros(2))
        plant = KinematicPlant(cfg, q0=q0)
    log = str(tmp_path / "loop.log")
    o = HilOptions(port="loopback", duration_s=duration, log_path=log, settle_s=0.05, **opts)
    link = LoopbackLink(o, Firmware(plant, boot_seed=7), faults)
    summary, error = run_hil(o, solver, encoder_decoding(cfg), link=link)
    return summary, error, _log(log), link


def _events(recs, kind=None):
    ev = [r for r in recs if r["type"] == "event"]
    return [r for r in ev if r["kind"] == kind] if kind else ev


def _tracking_start(recs):
    return _events(recs, "tracking_start")[0]["t_dev"]


def test_loopback_clean_run_confirms_every_command(tmp_path, cfg, solver):
    s, e, recs, _ = _loop(tmp_path, cfg, solver)
    assert e is None and s["stopped"] == "completed" and s["disable_confirmed"] is True
    assert s["unconfirmed_commands"] == 0 and s["faults"] == 0 and s["stale_frames"] == 0
    assert s["device"]["firmware_id"] == dv.FIRMWARE_ID and s["device"]["joints"] == 2
    assert s["tracking_samples"] >= 395 and s["los_error_deg"]["p95"] < 0.1
    assert recs[0]["timing"]["WATCHDOG_DISABLE_S"] == TM.WATCHDOG_DISABLE_S
    assert _events(recs)[-1]["kind"] == "motors_disabled"


def test_hil_report_shows_late_frames(tmp_path, cfg, solver, run_cli, capsys):
    """Issue 25's late frames (a telemetry frame overtaken by a control frame numbered
    later: here 1 ms of jitter around the ENABLE/DISABLE ACKs) are counted in the summary
    and shown beside the other link counters: in hil-report's table and in hil's own
    summary lines."""
    from gimbal_jax.cli.hil import _print_summary
    from gimbal_jax.hil.report import build_report

    s, e, recs, _ = _loop(tmp_path, cfg, solver, faults=Faults(jitter_ms=1.0, seed=0))
    assert e is None and s["stopped"] == "completed"
    late = s["late_frames"]
    assert late > 0 and late == sum(1 for r in recs if r["type"] == "telemetry"
                                    and r.get("late"))
    _, md = build_report(s["log"], simulate=False)
    assert f"| late_frames | {late} |" in md
    rc, out, err = run_cli(["hil-report", s["log"], "--no-sim"])
    assert rc == 0 and f"| late_frames | {late} |" in out, err
    capsys.readouterr()
    _print_summary(s)
    assert f"{late} late frames" in capsys.readouterr().out


def test_hil_sends_the_configs_gains_acknowledged_and_logs_them(tmp_path, cfg, solver):
    """HilOptions.gains: SET_GAINS in parts before ENABLE, every part acknowledged, the
    set logged (gains_set), the device runs exactly those (float32); the summary says so."""
    from gimbal_jax.twin.gimbal import controller_gains

    kind, g = controller_gains(cfg)
    g = {k: [float(x) * (1.25 if k == "kp_pos" else 1.0) for x in v] for k, v in g.items()}
    s, e, recs, link = _loop(tmp_path, cfg, solver, controller=kind, gains=g)
    assert e is None and s["controller"] == {"kind": "cascaded_pi", "gains_sent": True}
    ev = _events(recs, "gains_set")
    assert len(ev) == 1 and ev[0]["gains"]["kp_pos"] == g["kp_pos"]
    cmds = [r["kind"] for r in recs if r["type"] == "command"]
    assert cmds.index("set_gains") < cmds.index("enable")
    np.testing.assert_allclose(link.fw.gains["kp_pos"], g["kp_pos"], rtol=1e-6)
    s, e, recs, _ = _loop(tmp_path, cfg, solver, controller="stabilised", gains=g)
    assert isinstance(e, DeviceFault) and "does not run the stabilised" in str(e)
    assert s["disable_confirmed"] is True


def test_finding1_lost_fault_frame_the_hold_is_seen_in_telemetry(tmp_path, cfg, solver):
    """150 ms of lost heartbeats and the FAULT frame lost: the HOLD flag in telemetry
    is reported (a fault, an unexpected hold), the host re-enables and tracks on."""
    s, e, recs, link = _loop(tmp_path, cfg, solver,
                             Faults(deaf_after_s=0.25, deaf_for_s=0.15, lose_faults=1),
                             duration=0.6)
    assert e is None and s["stopped"] == "completed"
    assert link.tx.stats.lost_control_frames == 1 and s["fault_frames"] == 0
    assert s["unexpected_holds"] == 1 and s["faults"] == 1
    assert s["fault_kinds"] == {pr.FAULT_NAMES[pr.FAULT_WATCHDOG]: 1}
    hold, rec = _events(recs, "unexpected_hold")[0], _events(recs, "hold_recovered")[0]
    # recovered within the deafness plus one retry period, not at the end of the run
    assert rec["t_host"] - hold["t_host"] <= 0.15 + TM.COMMAND_RETRY_S + 0.01
    tel = [r for r in recs if r["type"] == "telemetry"]
    assert not any(r["flags"] & pr.FLAG_HOLD for r in tel if r["t_dev"] > rec["t_dev"])
    assert s["tracking_samples"] > 0 and s["disable_confirmed"] is True


def test_finding1_control_frames_go_first_and_the_oldest_telemetry_is_dropped(cfg):
    """The device's send buffer: ACK/FAULT before any queued telemetry, and a host that
    does not read loses the oldest telemetry, never a FAULT or an ACK."""
    fw = Firmware(KinematicPlant(cfg), boot_seed=1)
    tx = DeviceTransport(fw)
    tx.start(0.0)
    for k in range(TM.TX_TELEMETRY_FRAMES + 20):     # nobody reads
        tx.tick(k * 1e-3)
    tx.receive(pr.command(pr.ENABLE, 1), 0.1)
    frames = pr.FrameDecoder().feed(tx.take(1.0))
    assert frames[0].msg_id == pr.ACK                 # first, before older telemetry
    tel = [pr.decode_payload(f)["t_us"] for f in frames if f.msg_id == pr.TELEMETRY]
    assert len(tel) == TM.TX_TELEMETRY_FRAMES and tx.stats.tx_overflow_frames == 20
    assert tel[0] == 21000 and tel == sorted(tel)    # the newest kept, in order


def test_finding2_reset_with_the_port_kept_stops_by_default(tmp_path, cfg, solver):
    """A reset (new boot id, clock 0, motors off) is detected at the first telemetry
    frame after it: DISABLE confirmed, the reset logged, the run stopped (exit 2)."""
    s, e, recs, link = _loop(tmp_path, cfg, solver, Faults(reset_after_s=0.3), duration=1.0)
    assert isinstance(e, DeviceFault) and "device reset" in str(e) and "on_reset=stop" in str(e)
    assert s["resets"] == 1 and s["disable_confirmed"] is True
    reset = _events(recs, "device_reset")[0]
    assert reset["new_boot_id"] == link.fw.boot_id != reset["old_boot_id"]
    later = [r for r in recs[recs.index(reset):] if r["type"] == "command"]
    assert later and all(r["kind"] in ("disable", "heartbeat") for r in later)


def test_finding2_reset_rehome_never_replays_the_trajectory_clock(tmp_path, cfg, solver):
    """By the rule ``on_reset=rehome``: re-home to the pose where the reset interrupted
    the trajectory and resume from that trajectory time (paused, never replayed)."""
    s, e, recs, _ = _loop(tmp_path, cfg, solver, Faults(reset_after_s=0.35), duration=0.6,
                          on_reset="rehome")
    assert e is None and s["stopped"] == "completed" and s["resets"] == 1
    reset = _events(recs, "device_reset")[0]
    resume = _events(recs, "rehome")[0]["t_traj"]
    assert abs(resume - reset["t_traj"]) < 1e-9 and 0.1 < resume < 0.6
    t_sp = [r["t_traj"] for r in recs if r["type"] == "command" and "t_traj" in r]
    assert t_sp == sorted(t_sp)                        # never replayed
    assert max(t_sp) >= 0.58                           # the rest of it was tracked


def test_finding2_reset_with_reenumeration_over_a_pty(tmp_path, run_cli, artifact):
    """A Teensy resetting re-enumerates: the port vanishes and a new pty comes back with
    another boot id.  The host sees the new boot id (in INFO after reconnecting, or in
    a frame written just before the port vanished) and stops by the rule (exit 2); the
    DISABLE is acknowledged after a reconnect either way, and nothing is re-enabled."""
    dev = Device(tmp_path, "--plant", "kinematic", "--reset-after", "1.5",
                 "--reset-reenumerate")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "3")
    finally:
        stats = dev.stop()
    assert_one_line_error(rc, err, "device reset", "on_reset=stop", "motors disabled")
    assert stats["resets"] == 1 and s["resets"] == 1 and s["disable_confirmed"] is True
    recs = _log(log)
    kinds = [r["kind"] for r in _events(recs)]
    assert "link_lost" in kinds and "device_reset" in kinds, kinds
    i_reset = next(i for i, r in enumerate(recs) if r.get("kind") == "device_reset")
    cmds = [r["kind"] for r in recs[i_reset:]
            if r["type"] == "command" and r["kind"] != "heartbeat"]
    assert "enable" not in cmds and cmds[-1] == "disable"
    assert kinds[-1] == "motors_disabled"


def test_finding2_4_reset_seen_as_the_link_drops_reconnects_to_disable(tmp_path, cfg, solver):
    """The new boot id arrives in the last frame before the port vanishes: the host stops
    by the rule, finds the link gone, reconnects within reconnect_timeout_s, handshakes
    (no ENABLE), and ends with a confirmed DISABLE; if the port never comes back, the
    run says "DISABLE not confirmed"."""
    s, e, recs, _ = _loop(tmp_path, cfg, solver, Faults(
        reset_after_s=0.3, disconnect_after_s=0.3005, reconnect_after_s=0.3), duration=1.0)
    assert isinstance(e, DeviceFault) and "on_reset=stop" in str(e), e
    assert s["resets"] == 1 and s["reconnects"] == 1 and s["disable_confirmed"] is True
    ev = _events(recs)
    kinds = [r["kind"] for r in ev]
    assert kinds.index("device_reset") < kinds.index("link_lost") < kinds.index("reconnected")
    assert kinds[-1] == "motors_disabled"
    t_reset = _events(recs, "device_reset")[0]["t_host"]
    after = [r["kind"] for r in recs if r["type"] == "command" and r["t_host"] >= t_reset]
    assert "enable" not in after and "hello" in after and after[-1] in ("disable", "heartbeat")
    s, e, recs, _ = _loop(tmp_path, cfg, solver, Faults(
        reset_after_s=0.3, disconnect_after_s=0.3005), duration=1.0, reconnect_timeout_s=0.3)
    assert isinstance(e, DisableNotConfirmed) and "on_reset=stop" in str(e)
    assert s["disable_confirmed"] is False and _events(recs)[-1]["kind"] == "disable_unconfirmed"


def test_finding2_a_u32_wrap_is_not_a_reset_and_going_back_is_named():
    """Device time across the u32 µs wrap (71.6 min) is unwrapped, not taken for a
    reset (the boot id says that); time going back under the same boot id is a fault."""
    from gimbal_jax.hil.supervisor import ClockCheck

    c = ClockCheck()
    t0 = 2 ** 32 - 3000
    for k in range(6):
        t_dev, age, stale = c.update((t0 + 1000 * k) % 2 ** 32, k * 1e-3)
        assert not stale
    assert t_dev == pytest.approx((t0 + 5000) * 1e-6)
    with pytest.raises(LinkFault, match="backwards") as ex:
        c.update(1000, 6e-3)
    assert ex.value.name == "clock_backwards"


def test_finding3_a_nan_field_ends_in_a_confirmed_disable(tmp_path, cfg, solver):
    """A NaN in the telemetry current field: a named fault (not a traceback), the frame
    logged with null, the DISABLE acknowledged, the summary written."""
    s, e, recs, _ = _loop(tmp_path, cfg, solver, Faults(nan_after_s=0.3))
    assert isinstance(e, DeviceFault) and "non-finite" in str(e) and "current" in str(e)
    assert s["non_finite_frames"] >= 1 and s["disable_confirmed"] is True
    bad = [r for r in recs if r["type"] == "telemetry" and r["current"][0] is None]
    assert bad and recs[-1]["type"] == "summary"
    assert [r["kind"] for r in recs if r["type"] == "command"][-1] == "disable"


def test_finding3_a_bug_in_the_loop_still_disables(tmp_path, cfg, solver, monkeypatch):
    """Any exception (here a bug in the planner): DISABLE acknowledged, a complete log
    with its summary, then the exception itself."""
    calls = []

    def broken(self, t, q):
        calls.append(t)
        if len(calls) > 5:
            raise RuntimeError("a bug")
        return Planner.plan.__wrapped__(self, t, q)

    broken.__wrapped__ = Planner.plan
    monkeypatch.setattr(Planner, "plan", broken)
    monkeypatch.setattr(Planner.plan, "__wrapped__", broken.__wrapped__, raising=False)
    with pytest.raises(RuntimeError, match="a bug"):
        _loop(tmp_path, cfg, solver)
    recs = _log(tmp_path / "loop.log")
    assert recs[-1]["type"] == "summary" and recs[-1]["disable_confirmed"] is True
    assert recs[-1]["stopped"].startswith("internal error: RuntimeError")
    assert _events(recs)[-1]["kind"] == "motors_disabled"


def test_finding3_a_device_with_another_joint_count_is_refused(tmp_path, cfg, solver):
    """A 3-joint device for a 2-joint host: one error naming both sides, at the
    handshake, before any ENABLE."""
    three = load_config(CONFIGS / "three_axis.yaml")
    s, e, recs, _ = _loop(tmp_path, cfg, solver, plant=KinematicPlant(three))
    assert isinstance(e, LinkFault) and e.name == "protocol_mismatch"
    assert "joints: 3" in str(e) and "config has 2" in str(e)
    assert not any(r["type"] == "command" and r["kind"] == "enable" for r in recs)
    assert recs[-1]["type"] == "summary"


def test_finding4_the_device_disables_itself_when_the_host_dies(cfg):
    """Host silent: HOLD after WATCHDOG_HOLD_S, motors off and FAULT_HOST_SILENT latched
    after WATCHDOG_DISABLE_S; the fault survives ENABLE until CLEAR_FAULT."""
    fw = Firmware(PlantTwin(cfg))
    fw.handle(_frame(pr.command(pr.ENABLE, 1)))
    codes = {}
    while fw.t < 0.6:
        t = fw.t                                       # the tick's own time
        for b, a in fw.tick():
            if b is pr.fault:
                codes[a[0]] = t
    assert codes[pr.FAULT_WATCHDOG] == pytest.approx(TM.WATCHDOG_HOLD_S, abs=2e-3)
    assert codes[pr.FAULT_HOST_SILENT] == pytest.approx(TM.WATCHDOG_DISABLE_S, abs=2e-3)
    assert fw.state == dv.FAULTED and np.all(fw.v_cmd == 0.0) and fw.flags & pr.FLAG_FAULT
    assert fw.handle(_frame(pr.command(pr.ENABLE, 2)))[0][1][2] == pr.NACK_FAULTED
    assert fw.handle(_frame(pr.command(pr.CLEAR_FAULT, 3)))[0][0] is pr.ack
    assert fw.state == dv.OFF and fw.handle(_frame(pr.command(pr.ENABLE, 4)))[0][0] is pr.ack


def test_finding4_an_unacknowledged_disable_is_reported(tmp_path, cfg, solver):
    """The port vanishes for good: the DISABLE cannot be acknowledged, so the run says
    "DISABLE not confirmed" (never "motors disabled") and fails."""
    s, e, recs, _ = _loop(tmp_path, cfg, solver, Faults(disconnect_after_s=0.3),
                          duration=1.0, reconnect_timeout_s=0.3)
    assert isinstance(e, DisableNotConfirmed) and "DISABLE not confirmed" in str(e)
    assert "did not come back" in str(e) and s["disable_confirmed"] is False
    ev = _events(recs)
    assert ev[-1]["kind"] == "disable_unconfirmed"
    assert not any(r["kind"] == "motors_disabled" for r in ev if r["t_host"] > 0.3)


def test_finding5_a_truncated_frame_then_disable_is_obeyed_in_5_ms(cfg):
    """A truncated SET_POINT, then DISABLE, then silence: the device drops the partial
    frame after INTER_BYTE_TIMEOUT_S and obeys the DISABLE (not 90 bytes later, not
    never)."""
    fw = Firmware(KinematicPlant(cfg))
    fw.handle(_frame(pr.command(pr.ENABLE, 1)))
    cut = pr.set_point(2, fw.t_us, [0.1, 0.1], [0.0, 0.0])[:12]
    assert fw.receive(cut + pr.command(pr.DISABLE, 3)) == []
    acks = []
    for _ in range(10):
        fw.last_heartbeat = fw.t
        acks += [a for b, a in fw.tick() if b is pr.ack]
        if acks:
            break
    assert acks == [(pr.DISABLE, 3)] and fw.state == dv.OFF
    assert fw.t <= TM.INTER_BYTE_TIMEOUT_S + 2e-3 and fw.decoder.timeouts == 1


def test_finding6_a_frozen_clock_is_a_named_fault_not_a_hang(tmp_path, cfg, solver):
    """Telemetry keeps coming with the same device time: 'device clock frozen' within
    CLOCK_FROZEN_S, DISABLE acknowledged — while homing as while tracking."""
    for at in (0.02, 0.3):
        s, e, recs, link = _loop(tmp_path, cfg, solver, Faults(freeze_clock_after_s=at),
                                 duration=1.0)
        assert isinstance(e, LinkFault) and e.name == "clock_frozen", (at, e)
        assert link.clock < at + 0.2 and s["disable_confirmed"] is True


def test_finding7_repeated_and_replayed_frames_are_counted_not_used(tmp_path, cfg, solver):
    """Every telemetry frame sent 3×, and one frame 0.2 s old sent again: duplicates and
    the replay are counted and dropped; tracking is that of a clean run."""
    s, e, recs, _ = _loop(tmp_path, cfg, solver,
                          Faults(repeat_telemetry=3, replay_after_s=0.3, replay_age_s=0.2))
    assert e is None and s["stopped"] == "completed"
    assert s["duplicate_frames"] >= 2 * s["telemetry_samples"] - 10
    assert s["replayed_frames"] == 1 and s["stale_frames"] == 0
    t = [r["t_dev"] for r in recs if r["type"] == "telemetry"]
    assert t == sorted(t)                              # nothing old was taken as current
    assert s["tracking_samples"] >= 395 and s["los_error_deg"]["p95"] < 0.1


def test_finding7_a_duplicate_is_counted_without_a_full_decode(cfg, monkeypatch):
    """The receive path's fast check: a repeat (or replay) of the current boot's
    telemetry is counted and dropped on its boot id and sequence; only the first copy
    is decoded."""
    from gimbal_jax.hil import session as S
    from gimbal_jax.hil.counters import RunCounters

    class _Link:
        ser = None

        def now(self):
            return 0.0

    sess = S.Session(_Link(), None, RunCounters(), 2, [[-1, 1], [-1, 1]], None, None)
    sess.boot_id = 0x1234
    decoded = []
    real = pr.decode_payload
    monkeypatch.setattr(S.pr, "decode_payload", lambda f: decoded.append(f.seq) or real(f))
    sess.seqs.update(5)
    # two duplicates of the last, one replay (older than the late-frame window)
    for seq in (5, 5, (5 - 2 * pr.SEQ_WINDOW) & 0xFFFF):
        data = pr.telemetry(seq, 0x1234, 1000, 0, 0, 0, 0, [0, 0], [0, 0], [0, 0], [0, 0])
        sess._frame(pr.FrameDecoder().feed(data)[0])
    assert decoded == [] and sess.seqs.duplicates == 2 and sess.seqs.replayed == 1
    assert sess.seqs.last == 5 and sess.n.telemetry_samples == 0


def test_finding7_9_stale_telemetry_is_counted_and_stops_the_run(tmp_path, cfg, solver):
    """Telemetry suddenly 0.1 s late (a lagging link): each frame older than
    STALE_AGE_S is counted, logged as stale and not used; sustained, it stops the run
    by name; the DISABLE's ACK (control lane) still confirms."""
    s, e, recs, _ = _loop(tmp_path, cfg, solver,
                          Faults(delay_telemetry_after_s=0.3, delay_telemetry_s=0.1),
                          duration=1.0)
    assert isinstance(e, LinkFault) and e.name == "telemetry_stale", e
    assert s["stale_frames"] >= 200 and s["disable_confirmed"] is True
    stale = [r for r in recs if r["type"] == "telemetry" and r.get("stale")]
    assert stale and min(r["age_ms"] for r in stale) > TM.STALE_AGE_S * 1e3
    assert not any("err_deg" in r for r in stale)      # not used for tracking


def test_finding7_round_trips_over_the_bound_stop_the_run():
    from gimbal_jax.hil.supervisor import RoundTrips

    rt = RoundTrips()
    for r in (0.2, 0.001, 0.2, 0.2):                   # one slow echo is tolerated
        rt.update(r)
    with pytest.raises(LinkFault) as ex:
        rt.update(TM.ROUND_TRIP_LIMIT_S * 1.1)
    assert ex.value.name == "round_trip"


def test_finding8_a_version_mismatch_names_both_sides(tmp_path, run_cli, artifact):
    """A device speaking protocol 1: one line naming both versions, exit 2, and the
    bad-header count in the summary."""
    dev = Device(tmp_path, "--plant", "kinematic", "--protocol-version", "1")
    log = str(tmp_path / "hil.log")
    try:
        rc, s, err = _hil(run_cli, dev.port, artifact, log, "--duration", "1")
    finally:
        dev.stop()
    assert_one_line_error(rc, err, "speaks protocol version 1", "this host speaks 2")
    assert s["bad_headers"] > 0 and s["telemetry_samples"] == 0
    assert _log(log)[-1]["bad_headers"] == s["bad_headers"]


def test_finding9_nothing_stale_is_obeyed_by_the_device(cfg):
    """The setpoint does not survive DISABLE/ENABLE (ENABLE without a SET_POINT holds
    where the joints are), a SET_POINT outside the extrapolation window is refused, and
    a latched encoder fault survives ENABLE."""
    fw = Firmware(KinematicPlant(cfg))
    beat = lambda k: [fw.__setattr__("last_heartbeat", fw.t), fw.tick()][1:] * k
    fw.handle(_frame(pr.command(pr.ENABLE, 1)))
    fw.handle(_frame(pr.set_point(2, fw.t_us, [0.3, 0.2], [1.0, 0.5])))
    for _ in range(20):
        beat(1)
    q_then = fw.plant.q.copy()
    assert np.all(np.abs(q_then - [0.32, 0.21]) < 0.01)
    for mid, seq in ((pr.DISABLE, 3), (pr.ENABLE, 4)):  # the dead host's last command...
        assert fw.handle(_frame(pr.command(mid, seq)))[0][0] is pr.ack
    for _ in range(200):
        beat(1)
    # ...is not replayed (it would go to q + q̇·0.1 s = (0.42, 0.26)): it holds, to a count
    assert np.allclose(fw.plant.q, q_then, atol=3e-5)
    old = fw.handle(_frame(pr.set_point(5, fw.t_us - 2_000_000, [0.0, 0.0], [0.0, 0.0])))
    assert old[0][1][2] == pr.NACK_STALE
    stuck = Firmware(PlantTwin(cfg), stuck_encoder_after_s=0.0)
    stuck.handle(_frame(pr.command(pr.ENABLE, 1)))
    stuck.handle(_frame(pr.set_point(2, 0, [1.0, 0.0], [0.0, 0.0])))
    while stuck.state != dv.FAULTED and stuck.t < 0.5:
        stuck.last_heartbeat = stuck.t
        stuck.tick()
    assert stuck.fault_code == pr.FAULT_ENCODER
    assert stuck.handle(_frame(pr.command(pr.ENABLE, 3)))[0][1][2] == pr.NACK_FAULTED
    assert stuck.state == dv.FAULTED


def test_finding9_a_set_gains_part_lost_applies_nothing(cfg):
    fw = Firmware(KinematicPlant(cfg))
    gains = {k: np.full(2, v) for k, v in DEFAULT_GAINS.items()}
    gains["kp_pos"] = np.array([7.0, 8.0])
    (frame,) = pr.set_gains_parts(1, gains)
    assert fw.handle(_frame(frame))[0][0] is pr.ack
    np.testing.assert_allclose(fw.gains["kp_pos"], [7.0, 8.0])
    stab = {k: np.ones(2) for k in pr.GAIN_SETS[pr.CONTROLLER_STABILISED]}
    part = pr.set_gains_parts(2, stab, pr.CONTROLLER_STABILISED)[0]
    assert fw.handle(_frame(part))[0][1][2] == pr.NACK_UNSUPPORTED


def test_host_side_modules_know_the_device_only_through_the_protocol():
    """The new host-side modules (session, supervisor, timing) import neither the
    device side (device, server, transport, loopback) nor the twin."""
    import ast
    import pathlib

    root = pathlib.Path(__file__).resolve().parents[1] / "gimbal_jax" / "hil"
    banned = {"device", "server", "transport", "loopback"}
    for name in ("session", "supervisor", "timing", "host", "link", "counters", "log"):
        tree = ast.parse((root / f"{name}.py").read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom):
                mods = {node.module or ""} | {a.name for a in node.names}
                assert not {m.split(".")[-1] for m in mods} & banned, (name, mods)
                assert not any("twin" in m for m in mods), (name, mods)


def _pipe_server(r_w, frame, seq):
    """A VirtualDevice whose port is the write end of a pipe and whose transport holds one
    frame (``seq``: its intact telemetry number), for :meth:`VirtualDevice._flush`."""
    import fcntl
    import types

    from gimbal_jax.hil.server import VirtualDevice
    from gimbal_jax.hil.transport import DeviceStats

    r, w = r_w
    fcntl.fcntl(w, 1031, 4096)                          # F_SETPIPE_SZ: a pty-sized buffer
    os.set_blocking(w, False)
    queue = [[(frame, seq)]]
    dev = object.__new__(VirtualDevice)
    dev.pending, dev.frames, dev.master, dev.stats = b"", [], w, DeviceStats()
    dev.tx = types.SimpleNamespace(take_frames=lambda now, limit: queue.pop() if queue else [])
    return dev


def _reader(r, got, size, after_s, go=None):
    """A host thread reading ``size`` bytes into ``got``, ``after_s`` after the start (or
    after the event ``go``)."""
    import threading

    def host():
        if go is not None:
            go.wait(30)
        time.sleep(after_s)
        while len(got) < size:
            try:
                data = os.read(r, 65536)
            except OSError:                              # the test closed the pipe
                return
            if not data:
                return
            got.extend(data)
    t = threading.Thread(target=host, daemon=True)
    t.start()
    return t


def test_server_finishes_a_frame_it_began_while_the_host_reads(monkeypatch):
    """A frame the pty took only in part (the host behind in its reads) is finished in
    the same flush as soon as the host reads on, not a period later: a tail that waits
    past the host's inter-byte timeout makes it drop a frame written intact (seen under
    CI load in test_fault_injection_keeps_tracking_and_loses_no_valid_sample).  The wait
    is widened here so that a loaded machine's scheduling cannot end it first; the
    window itself is half the host's timeout."""
    from gimbal_jax.hil import server, timing

    assert server._FINISH_FRAME_S == timing.INTER_BYTE_TIMEOUT_S / 2
    monkeypatch.setattr(server, "_FINISH_FRAME_S", 30.0)
    pipe = os.pipe()
    try:
        frame = bytes(range(256)) * 24                   # 6,144 bytes: more than fits
        dev, got = _pipe_server(pipe, frame, 7), bytearray()
        t = _reader(pipe[0], got, len(frame), 0.001)     # reads 1 ms after the flush began
        server.VirtualDevice._flush(dev, 0.0)
        t.join(timeout=30)
        assert dev.pending == b"" and bytes(got) == frame
        assert dev.stats.intact_telemetry_runs == [[7, 7]] and dev.stats.stalled_telemetry == 0
    finally:
        os.close(pipe[0])
        os.close(pipe[1])


def test_a_frame_whose_tail_waited_past_the_window_is_stalled_not_intact():
    """The host reads only once the first flush has given up on the full port (after
    _FINISH_FRAME_S): the tail goes out at the next flush, and the frame (bytes intact,
    but late enough for a receiver to drop it) is counted stalled, not intact — so the
    fault-injection test's "every intact sample is logged" asks nothing of the host that
    the device's own timing broke."""
    import threading

    from gimbal_jax.hil import server

    pipe, go = os.pipe(), threading.Event()
    try:
        frame = bytes(range(256)) * 24
        dev, got = _pipe_server(pipe, frame, 7), bytearray()
        t = _reader(pipe[0], got, len(frame), 0.0, go)
        server.VirtualDevice._flush(dev, 0.0)
        assert 0 < len(dev.pending) < len(frame)         # gave up on a full port
        go.set()
        while t.is_alive() and len(got) < len(frame) - len(dev.pending):
            time.sleep(0.005)
        server.VirtualDevice._flush(dev, 0.0)            # the next period: the tail
        t.join(timeout=30)
        assert bytes(got) == frame and dev.pending == b""
        assert dev.stats.intact_telemetry_runs == [] and dev.stats.stalled_telemetry == 1
    finally:
        go.set()
        os.close(pipe[0])
        os.close(pipe[1])
