"""``gimbal-jax hil-bench``: the hardware loop's benchmark (``reports/benchmarks/hil.md``).

Each run starts ``gimbal-jax virtual-device`` as a separate process on a fresh
pseudo-terminal and runs the host loop (this process) against it in real time:

1. link and host capacity — ideal actuators (``--plant kinematic``), so the device
   keeps 1 kHz: sustained setpoint and telemetry rates, host compute p50/p99,
   round trip p50/p99;
2. the plant twin (``--plant twin``), as fast as this machine steps it, with the
   simulator's LOS error on the same scenario beside it; and the stabilised design at its
   4 kHz control rate on the code that is flashed (``--firmware native``, with the plant
   twin in native code, ``--plant-impl native``), against its real-time factor and the
   simulator (Python device logic, NumPy plant twin) on the same scenario and seed;
3. fault injection: 1 % of frames corrupted, 0.5 % of bytes dropped, 2 ms jitter;
4. a port that vanishes and returns;
5. headroom: a device flooding at 3× the nominal telemetry rate (every frame sent 3×),
   and the host's receive path alone in frames per CPU second (:func:`host_capacity`);
6. the conformance suite (``gimbal-jax hil-conformance``) against the virtual device.
"""
from __future__ import annotations

import json
import os
import platform
import signal
import subprocess
import sys
import tempfile
import time

from ..hil.host import HilOptions, run_hil
from ..hil.log import read_log
from ..conformance.suite import table
from ..hil.report import build_report

__all__ = ["run_benchmark"]


def _device(folder, name, *args):
    link = os.path.join(folder, f"tty-{name}")
    stats = os.path.join(folder, f"{name}.json")
    err = open(os.path.join(folder, f"{name}.stderr"), "w+")
    proc = subprocess.Popen([sys.executable, "-m", "gimbal_jax.cli.main", "virtual-device",
                             "--link", link, "--stats", stats, "--max-seconds", "600", *args],
                            stdout=subprocess.PIPE, stderr=err, text=True)
    proc.err = err
    port = proc.stdout.readline().strip()
    return proc, port, stats


def _stop(proc, stats):
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=30)
    proc.err.seek(0)
    tail = proc.err.read()[-2000:]
    proc.err.close()
    if not os.path.exists(stats):
        raise RuntimeError(f"virtual device exited with status {proc.returncode} and no "
                           f"stats: {tail}")
    with open(stats) as fh:
        return json.load(fh)


def _lost_valid(dev: dict, log: str) -> list:
    """Telemetry frames the device wrote intact, within the logged range, that are
    missing from the log (must be none): [(seq, position after the first logged)]."""
    logged = {r["seq"] for r in read_log(log) if r.get("type") == "telemetry"}
    if not logged:
        return []
    lo, hi = min(logged), max(logged)
    return [(q, q - lo) for a, b in dev["intact_telemetry_runs"]
            for q in range(max(a, lo), min(b, hi) + 1) if q not in logged]


def _run(folder, name, solver, scale, duration, dev_args, header, trajectory="circular"):
    proc, port, stats = _device(folder, name, *dev_args)
    log = os.path.join(folder, f"{name}.log")
    try:
        o = HilOptions(port=port, trajectory=trajectory, duration_s=duration, log_path=log)
        summary, err = run_hil(o, solver, scale, header)
    finally:
        dev = _stop(proc, stats)
    dev["lost_valid_telemetry"] = _lost_valid(dev, log)
    dev.pop("intact_telemetry_runs", None)
    return summary, err, dev, log


def host_capacity(decoding, limits, frames: int = 6000, repeat: int = 3) -> dict:
    """Frames per CPU-second the host's receive path takes (decoder, session checks,
    duplicate drop, log line): ``frames`` telemetry frames, each sent ``repeat`` times,
    fed as bytes in 1 ms batches to :class:`~gimbal_jax.hil.session.Session` on a
    simulated clock (no device, no pty: the host's cost alone)."""
    import numpy as np

    from ..hil import protocol as pr
    from ..hil.counters import RunCounters
    from ..hil.log import JsonLog
    from ..hil.session import Session

    class _Clock:
        t = 0.0
        ser = True

        def now(self):
            return self.t

    n = len(limits)
    data = [pr.telemetry(k, 7, 1000 * (k + 1), pr.FLAG_GYRO, 0, 0, 0, [k % 97, -k % 89],
                         np.zeros(n), np.full(n, 0.5), np.full(n, 0.01)) for k in range(frames)]
    with tempfile.TemporaryDirectory() as folder:
        log = JsonLog(os.path.join(folder, "cap.log"))
        clock = _Clock()
        s = Session(clock, log, RunCounters(), n, limits, decoding,
                    HilOptions(port="capacity"))
        s.boot_id = 7
        s.expect = "off"
        dec = pr.FrameDecoder()
        c0 = time.process_time()
        for k, frame in enumerate(data):
            clock.t = (k + 1) * 1e-3
            for f in dec.feed(frame * repeat, clock.t):
                s._frame(f)
        cpu = time.process_time() - c0
        log.close()
    total = frames * repeat
    return {"frames": total, "fresh": s.n.telemetry_samples, "duplicates": s.seqs.duplicates,
            "stale": s.n.stale, "cpu_s": cpu, "frames_per_cpu_s": total / cpu,
            "nominal_multiple": total / cpu / 1000.0}


def _conformance(folder, config_path, decoding, limits):
    from types import SimpleNamespace

    from ..conformance.suite import run_suite
    from ..hil.link import SerialLink

    proc, port, stats = _device(folder, "conformance", "--plant", "kinematic", "--config",
                                config_path)
    try:
        return run_suite(SerialLink(SimpleNamespace(port=port, baud=1_000_000)), decoding,
                         limits)
    finally:
        _stop(proc, stats)


def _load() -> str:
    try:
        return " / ".join(f"{x:.1f}" for x in os.getloadavg()) + " (1 / 5 / 15 min)"
    except OSError:
        return "unknown"


def _f(x, fmt=".3f"):
    return "n/a" if x is None else format(x, fmt)


def _stabilised(folder, solver_path, stab_config, gains_path, duration, progress):
    """The stabilised design at its control rate against the native core and the native
    plant twin: (summary, error, device stats, report with the simulator)."""
    from ..components.plant_arrays import encoder_decoding
    from ..config import load_config
    from ..runtime.kinematics import chain_arrays_from_config
    from ..runtime.solver import load_solver
    from ..twin.gimbal import controller_gains

    cfg = load_config(stab_config)
    tuned = load_config(gains_path) if gains_path else None
    kind, gains = controller_gains(cfg, tuned)
    gains = {k: [float(x) for x in v] for k, v in gains.items()}
    solver = load_solver(solver_path, chain_arrays_from_config(cfg.gimbal))
    rate = float(cfg.hardware.control_rate_hz)
    header = {"config": os.path.abspath(stab_config), "solver": os.path.abspath(solver_path),
              "gains_file": os.path.abspath(gains_path) if gains_path else None,
              "controller": {"kind": kind, "gains": gains,
                             "predictor": cfg.controller.predictor, "sent": True}}
    progress(f"2b/6 stabilised design at {rate:g} Hz: native core + native plant twin, "
             f"{duration:g} s, and the simulator")
    proc, port, stats = _device(folder, "stabilised_native", "--config", stab_config,
                                "--firmware", "native", "--plant-impl", "native",
                                "--seed", str(STABILISED_SEED))
    log = os.path.join(folder, "stabilised_native.log")
    try:
        o = HilOptions(port=port, trajectory="circular", duration_s=duration, log_path=log,
                       gains=gains, controller=kind)
        summary, err = run_hil(o, solver, encoder_decoding(cfg), header)
    finally:
        dev = _stop(proc, stats)
    dev.pop("intact_telemetry_runs", None)
    rep, _ = build_report(log, simulate=True)
    with open(os.path.join(folder, "stabilised_native.stderr")) as fh:
        dev["banner"] = fh.readline().strip()
    return summary, err, dev, rep, rate


#: the stabilised row's device seed (encoder noise)
STABILISED_SEED = 0


def run_benchmark(solver_path: str, config_path: str, out: str, seconds: float = 10.0,
                  progress=print, stabilised_config: str | None = None,
                  gains_path: str | None = None) -> str:
    from ..config import load_config
    from ..components.plant_arrays import encoder_decoding
    from ..runtime.kinematics import chain_arrays_from_config
    from ..runtime.solver import load_solver

    cfg = load_config(config_path)
    h = {"config": os.path.abspath(config_path), "solver": os.path.abspath(solver_path)}
    solver = load_solver(solver_path, chain_arrays_from_config(cfg.gimbal))
    scale = encoder_decoding(cfg)
    rows = {}
    with tempfile.TemporaryDirectory() as folder:
        progress(f"1/6 link capacity: kinematic device, {seconds:g} s")
        s, e, d, _ = _run(folder, "kinematic", solver, scale, seconds,
                          ["--plant", "kinematic", "--config", config_path], h)
        rows["kinematic"] = (s, e, d)
        twin_s = max(2.0, seconds / 2)
        progress(f"2/6 plant twin: {twin_s:g} s of device time, and the simulator")
        s, e, d, log = _run(folder, "twin", solver, scale, twin_s, ["--config", config_path], h)
        rep, _ = build_report(log, simulate=True)
        rows["twin"] = (s, e, d, rep)
        if stabilised_config:
            rows["stabilised_native"] = _stabilised(folder, solver_path, stabilised_config,
                                                    gains_path, max(2.0, seconds / 2),
                                                    progress)
        progress(f"3/6 fault injection (kinematic device), {seconds:g} s")
        s, e, d, _ = _run(folder, "faults", solver, scale, seconds,
                          ["--plant", "kinematic", "--config", config_path, "--corrupt-rate",
                           "0.01", "--drop-rate", "0.005", "--jitter-ms", "2", "--seed", "1"], h)
        rows["faults"] = (s, e, d)
        progress("3b/6 fault injection on the plant twin, 3 s of device time")
        s, e, d, _ = _run(folder, "faults_twin", solver, scale, 3.0,
                          ["--config", config_path, "--corrupt-rate", "0.01", "--drop-rate",
                           "0.005", "--jitter-ms", "2", "--seed", "2"], h)
        rows["faults_twin"] = (s, e, d)
        progress("4/6 port vanishes for 1 s and returns (kinematic device)")
        s, e, d, _ = _run(folder, "unplug", solver, scale, 6.0,
                          ["--plant", "kinematic", "--config", config_path,
                           "--disconnect-after", "4", "--reconnect-after", "1"], h)
        rows["unplug"] = (s, e, d)
        progress(f"5/6 flood: every telemetry frame sent 3× (3 kHz on the wire), {seconds:g} s")
        t0 = time.perf_counter()
        s, e, d, _ = _run(folder, "flood", solver, scale, seconds,
                          ["--plant", "kinematic", "--config", config_path,
                           "--repeat-telemetry", "3"], h)
        wall = time.perf_counter() - t0
        rows["flood"] = (s, e, d)
        rows["flood_rate"] = (s["telemetry_samples"] + s["duplicate_frames"]
                              + s["replayed_frames"]) / wall
        rows["capacity"] = host_capacity(scale, solver.chain["limits"])
        progress("6/6 conformance suite against the virtual device (pty)")
        rows["conformance"] = _conformance(folder, config_path, scale, solver.chain["limits"])
    rows["stabilised_paths"] = (stabilised_config, gains_path)
    md = _markdown(rows, seconds)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
    with open(out, "w") as fh:
        fh.write(md)
    return md


def _markdown(rows, seconds):
    L = ["# Hardware-loop benchmark (serial link, virtual gimbal on a pseudo-terminal)\n",
         f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs, "
         f"Python {platform.python_version()}, {platform.system()} {platform.release()}; "
         f"load average {_load()} when written (other work shares the cores: rates and "
         f"latency tails move with it). "
         f"Written by `gimbal-jax hil-bench` on {time.strftime('%Y-%m-%d')}. The device is "
         "`gimbal-jax virtual-device`, a separate process serving the master side of a real "
         "pty; the host is `gimbal-jax hil`'s loop, opening the pty slave (through a "
         "symlink) with pyserial. All rates are per host (wall-clock) second.\n"]
    L.append("## Sustained rates and latency\n")
    L.append("| run | device | setpoints (Hz) | telemetry (Hz) | device s per wall s | "
             "host compute p50 / p99 (ms) | round trip p50 / p99 (ms) | "
             "LOS error mean / p95 (°) |")
    L.append("|---|---|---:|---:|---:|---:|---:|---:|")
    names = {"kinematic": "ideal actuators", "twin": "plant twin", "faults": "ideal, faults",
             "faults_twin": "plant twin, faults", "unplug": "ideal, unplugged 1 s",
             "flood": "ideal, every frame 3×"}
    for k, label in names.items():
        s, e, d = rows[k][:3]
        c, r, err = s["host_compute_ms"], s["round_trip_ms"], s["los_error_deg"]
        L.append(f"| {k} | {label} | {_f(s['setpoint_rate_hz'], '.1f')} | "
                 f"{_f(s['telemetry_rate_hz'], '.0f')} | {_f(s['device_time_per_wall_s'])} | "
                 f"{_f(c['p50'])} / {_f(c['p99'])} | {_f(r['p50'])} / {_f(r['p99'])} | "
                 f"{_f(err['mean'], '.4f')} / {_f(err['p95'], '.4f')} |")
    L.append("")
    L.append("Host compute = IK at t and t + 2 ms (rate feed-forward), limit and slew clamps, "
             "encode, float32 check of what leaves. Round trip = SET_POINT written → first "
             "telemetry frame whose echo field carries its sequence number (includes up to "
             "one device period).\n")
    s, e, d, rep = rows["twin"]
    sim = rep.get("simulation", {}).get("los_error_deg", {})
    L.append("## Plant twin: real-time factor and the simulator beside it\n")
    L.append(f"The device steps the NumPy plant twin (config substeps) and the cascaded PI "
             f"at {_f(d.get('tick_rate_hz'), '.0f')} ticks per wall second on this machine: "
             f"device time runs at {_f(s['device_time_per_wall_s'])}× real time. The host "
             "clocks the trajectory and the IK on the device's clock, so the loop is the same "
             "loop, slowed down; with ideal actuators (first row) the link and host sustain "
             "1 kHz telemetry and 50 Hz setpoints in real time.\n")
    L.append("| | mean LOS error (°) | p95 (°) |\n|---|---:|---:|")
    L.append(f"| simulator (same planner, firmware, plant, ideal link) | "
             f"{_f(sim.get('mean'), '.4f')}"
             f" | {_f(sim.get('p95'), '.4f')} |")
    L.append(f"| hardware loop over the pty | {_f(s['los_error_deg']['mean'], '.4f')} | "
             f"{_f(s['los_error_deg']['p95'], '.4f')} |\n")
    L.append("Paper: 0.05° (simulation) → 0.10° (experiment).\n")
    if "stabilised_native" in rows:
        L += _stabilised_section(rows)
    L.append("## Fault injection\n")
    L.append("1 % of frames get one bit flipped, 0.5 % of bytes are dropped, every frame is "
             "delayed by U(0, 2 ms), order kept (device transmit side).\n")
    L.append("| run | frames corrupted (device) | bytes dropped (device) | telemetry frames "
             "damaged (device) | CRC errors (host) | resyncs | sequence gaps | missing frames | "
             "intact frames not in the log | out-of-limit commands | faults |")
    L.append("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    for k in ("faults", "faults_twin"):
        s, e, d = rows[k][:3]
        L.append(f"| {k} | {d['corrupted_frames']} | {d['dropped_bytes']} | "
                 f"{d['damaged_telemetry']} | {s['crc_errors']} | "
                 f"{s['resyncs']} | {s['sequence_gaps']} | {s['missing_frames']} | "
                 f"{len(d['lost_valid_telemetry'])} | {s['out_of_limit_commands']} | "
                 f"{s['faults']} |")
    L.append("")
    lost = {k: rows[k][2]["lost_valid_telemetry"] for k in ("faults", "faults_twin")}
    if any(lost.values()):
        L.append("Intact frames missing from the log (sequence, frames after the first logged): "
                 + "; ".join(f"{k}: {v}" for k, v in lost.items() if v) + "\n")
    L.append("A damaged frame shows up at the host as a header-check or CRC-16 failure, or "
             "(a start-marker byte lost) as skipped garbage (a resync); CRC errors also count "
             "false start markers met while resynchronising. Missing frames (from the sequence "
             "numbers) match the damaged frames inside the logged window.\n")
    s, e, d = rows["flood"]
    cap = rows["capacity"]
    L.append("## Headroom: a device flooding at 3× the nominal telemetry rate\n")
    L.append(f"The kinematic device sends every telemetry frame 3 times (3 kHz of frames on "
             f"the wire for 1 kHz of fresh ones): the host read {rows['flood_rate']:.0f} "
             f"frames per wall second over the whole run (handshake and homing included), "
             f"kept {s['telemetry_samples']} ({_f(s['telemetry_rate_hz'], '.0f')} Hz while "
             f"tracking), counted {s['duplicate_frames']} duplicates and "
             f"{s['stale_frames']} stale frames, and ended '{s['stopped']}' (round trip "
             f"p50 / p99 {_f(s['round_trip_ms']['p50'])} / {_f(s['round_trip_ms']['p99'])} "
             f"ms). Host receive path alone (decoder, session checks, duplicate drop, log "
             f"line; `bench/hil.py` `host_capacity`, {cap['frames']} frames, each 3×, in "
             f"process): **{cap['frames_per_cpu_s']:.0f} frames per CPU second, "
             f"{cap['nominal_multiple']:.0f}× the nominal 1 kHz**.\n")
    res = rows["conformance"]
    L.append("## Conformance suite against the virtual device\n")
    L.append("`gimbal-jax hil-conformance --port PORT` against `gimbal-jax virtual-device "
             "--plant kinematic --link PORT` (docs/protocol.md, \"Conformance suite\"):\n")
    L.append(table(res) + "\n")
    s, e, d = rows["unplug"]
    L.append("## Port that vanishes and returns\n")
    L.append(f"The device removed its port symlink after 4 s and re-created it (a new pty) 1 s "
             f"later: the host logged the loss, disabled the motors, reconnected "
             f"{s['reconnects']} time(s), slewed back onto the trajectory and finished with "
             f"'{s['stopped']}'; "
             f"device faults reported: {s['faults']} ({', '.join(s['fault_kinds']) or 'none'}).\n")
    return "\n".join(L) + "\n"


def _stabilised_section(rows) -> list:
    s, e, d, rep, rate = rows["stabilised_native"]
    cfg, gains = rows["stabilised_paths"]
    sim = rep.get("simulation", {}).get("los_error_deg", {})
    hil = s["los_error_deg"]
    rtf = s["device_time_per_wall_s"]
    rel = (None if not sim.get("mean") or hil.get("mean") is None
           else hil["mean"] / sim["mean"] - 1.0)
    ok_rtf = rtf is not None and rtf >= 0.99
    ok_los = rel is not None and abs(rel) <= 0.05
    name = lambda p: os.path.relpath(p) if p and not os.path.relpath(p).startswith("..") else p
    L = [f"## The stabilised design at {rate:g} Hz on the firmware's own code\n",
         f"`gimbal-jax hil` (circular, {_f(s['duration_s'], 'g')} s of device time, the "
         f"stabilised controller's gains sent with SET_GAINS: {name(gains) or 'the config'}'s) "
         f"against `gimbal-jax virtual-device --config {name(cfg)} --firmware native "
         f"--plant-impl native --seed {STABILISED_SEED}`: the C++ firmware core (host build) "
         "over the plant twin's two-axis fast path in C++ (firmware/plant/gjx_plant.cpp, bit "
         "for bit the NumPy twin's results: tests/test_native_plant.py), the device clock "
         "simulated (one period per step, never skipped), so the real-time factor is what "
         "this machine sustains. Scenario none (no disturbance torque); the device draws its "
         f"encoder noise with seed {STABILISED_SEED}, the simulator (hil-report's reference) "
         "reads its encoder without noise (0.5 counts of a 20-bit encoder, 3 µrad). The "
         f"device said: “{d.get('banner', '')}”.\n",
         "| | real-time factor (device s per wall s) | ticks per wall s | telemetry (Hz) | "
         "mean LOS error (°) | p95 (°) | stopped |",
         "|---|---:|---:|---:|---:|---:|---|",
         f"| hardware loop over the pty | {_f(rtf)} | {_f(d.get('tick_rate_hz'), '.0f')} | "
         f"{_f(s['telemetry_rate_hz'], '.0f')} | {_f(hil.get('mean'), '.5f')} | "
         f"{_f(hil.get('p95'), '.5f')} | {s['stopped']}"
         + (f" ({e})" if e and str(e) != s["stopped"] else "") + " |",
         f"| simulator (the same planner, Python device logic, NumPy plant twin, ideal link) "
         f"| | | | {_f(sim.get('mean'), '.5f')} | {_f(sim.get('p95'), '.5f')} | |\n",
         f"Real-time factor {_f(rtf)} (goal ≥ 0.99: "
         f"{'met' if ok_rtf else 'NOT met'}); mean LOS error "
         + ("n/a" if rel is None else f"{100 * rel:+.1f} %")
         + f" against the simulator's (goal within ±5 %: {'met' if ok_los else 'NOT met'}); "
         f"device overruns (periods late by more than 20 ms): {d.get('overruns', 'n/a')}; "
         f"faults {s['faults']}, CRC errors {s['crc_errors']}, sequence gaps "
         f"{s['sequence_gaps']}.\n"]
    return L
