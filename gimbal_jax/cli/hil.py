"""``gimbal-jax hil``, ``gimbal-jax virtual-device`` and ``gimbal-jax hil-report``:
the hardware loop over serial (no JAX in any of them)."""
from __future__ import annotations

import math
import os
import sys

from .common import UserError, config_note, default_config_path, print_json


def add_parser(sub) -> None:
    p = sub.add_parser("hil", help="drive a gimbal over serial with an exported solver",
                       description="Host loop of the hardware setup: reads telemetry, runs the "
                                   "exported solver at --ik-rate on the named trajectory, sends "
                                   "setpoints with rate feed-forward and heartbeats, logs every "
                                   "sample and command (JSON lines).  Exit status 2 when the "
                                   "port cannot be opened or does not come back after a loss, "
                                   "on a device fault, reset, protocol mismatch or untrusted "
                                   "clock, and whenever the final DISABLE is not "
                                   "acknowledged.")
    p.add_argument("--port", required=True,
                   help="anything pyserial opens: /dev/ttyACM0, socket://host:port, a pty")
    p.add_argument("--solver", required=True, help="exported solver artifact (.npz)")
    p.add_argument("--trajectory", default="circular",
                   help="sinusoidal, circular, step, moving20, moving45 or near_limits")
    p.add_argument("--duration", type=float, default=5.0, help="s of device time (default 5)")
    p.add_argument("--ik-rate", type=float, default=50.0, help="Hz (default 50)")
    p.add_argument("--log", default=None, help="append the JSON-lines log to FILE")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--config", default=None, help="gimbal config YAML (default two_axis.yaml)")
    p.add_argument("--baud", type=int, default=None, help="default: hardware.serial_baud")
    p.add_argument("--max-slew", type=float, default=3.0, help="rad/s command slew limit")
    p.add_argument("--reconnect-timeout", type=float, default=5.0,
                   help="s to wait for a lost port to come back (default 5)")
    p.add_argument("--telemetry-timeout", type=float, default=0.5,
                   help="s without telemetry before the link counts as lost")
    p.add_argument("--gains", default=None,
                   help="a config whose controller.gains override --config's (gimbal-jax "
                        "tune's tuned.yaml); the effective gains are sent with SET_GAINS")
    p.add_argument("--no-gains", action="store_true",
                   help="send no SET_GAINS (the device keeps its own gains)")
    p.add_argument("--phase", type=float, default=0.0,
                   help="s: start the trajectory at its time PHASE (a simulated replicate's "
                        "phase; default 0)")
    p.add_argument("--scenario", default="none",
                   help="the disturbance the device plays on the structure (none, S1, S2, S3: "
                        "virtual-device --scenario, or impulses applied to a real rig), "
                        "recorded in the log so that hil-report's simulator plays the same; "
                        "never sent to the device (default none)")
    p.add_argument("--scenario-seed", type=int, default=0,
                   help="the seed the device draws S2 with (virtual-device --seed)")
    p.add_argument("--on-reset", default="stop", choices=("stop", "rehome"),
                   help="a device reset (new boot id): stop the run (default, exit 2) or "
                        "re-home once and resume the trajectory where it was interrupted")
    p.add_argument("--onboard-ik", action="store_true",
                   help="send the trajectory's target (SET_TARGET) instead of joint setpoints: "
                        "the device solves the IK on board (docs/protocol.md, 'On-board IK'; "
                        "a device that does not advertise it is refused, exit 2); homing "
                        "still sends the host's setpoints")
    p.set_defaults(func=run_hil_cmd)

    v = sub.add_parser("virtual-device", help="a virtual gimbal on a pseudo-terminal",
                       description="Open a pseudo-terminal pair, print the port path as the "
                                   "first line of standard output, and serve the device "
                                   "firmware (NumPy plant twin + the config's controller at "
                                   "its control rate) on it until SIGINT/SIGTERM or "
                                   "--max-seconds.")
    v.add_argument("--config", default=None, help="config YAML (default two_axis.yaml)")
    v.add_argument("--firmware", default="python", choices=("python", "native"),
                   help="the device logic: python (hil/device.py, default) or native: the "
                        "C++ firmware core (gimbal_jax/firmware, built for this host with g++ "
                        "or $CXX, cached) that is flashed to a board; exit 2 if it cannot be "
                        "built")
    v.add_argument("--solver", default=None,
                   help="exported solver artifact (.npz): the device solves SET_TARGET on "
                        "board with it (on-board IK, advertised in INFO; python: the NumPy "
                        "runtime, native: the C++ hybrid of export --target c); default: "
                        "no on-board IK")
    v.add_argument("--scenario", default="none",
                   help="disturbance torque on the structure, as gimbal-jax simulate plays "
                        "it (paper Table 2: S1 sinusoid, S2 random, S3 impulse 0.10 N m in "
                        "[2, 2.1) s; components/disturbances.py) on the plant twin's clock "
                        "from power-up; S2 drawn with --seed; none (default) plays nothing")
    v.add_argument("--speed", type=float, default=1.0, help="times real time (default 1)")
    v.add_argument("--link", default=None,
                   help="keep a symlink PATH to the pty (removed on a simulated unplug)")
    v.add_argument("--plant", default="twin", choices=("twin", "kinematic"),
                   help="twin: the NumPy plant twin; kinematic: ideal actuators (link tests)")
    v.add_argument("--plant-impl", default="auto", choices=("auto", "numpy", "native"),
                   help="the plant twin's code: numpy (twin/plant.py), native (its two-axis "
                        "fast path in C++, firmware/plant/gjx_plant.cpp, built for this host "
                        "with g++ or $CXX and cached; bit for bit the NumPy twin's results, "
                        "tests/test_native_plant.py; a plant it does not cover, not two "
                        "joints or a moving base, is refused: exit 2), or auto (default): "
                        "native with --firmware native where it covers the plant, else numpy "
                        "(said on stderr); what keeps a 4 kHz design in real time")
    v.add_argument("--substeps", type=int, default=None,
                   help="override plant.substeps (fewer is faster, less accurate)")
    v.add_argument("--corrupt-rate", type=float, default=0.0, help="fraction of frames corrupted")
    v.add_argument("--drop-rate", type=float, default=0.0, help="fraction of bytes dropped")
    v.add_argument("--jitter-ms", type=float, default=0.0, help="max added latency per frame")
    v.add_argument("--disconnect-after", type=float, default=None,
                   help="s of wall time after which the port vanishes")
    v.add_argument("--reconnect-after", type=float, default=None,
                   help="s the port stays away (default: never returns)")
    v.add_argument("--stuck-encoder-after", type=float, default=None,
                   help="device s after which joint 0's encoder freezes")
    v.add_argument("--reset-after", type=float, default=None,
                   help="s after which the firmware resets (new boot id), the port kept")
    v.add_argument("--reset-reenumerate", action="store_true",
                   help="with --reset-after: the port also vanishes for 0.5 s (USB)")
    v.add_argument("--lose-faults", type=int, default=0, help="lose the first K FAULT frames")
    v.add_argument("--lose-acks", type=int, default=0, help="lose the first K ACK frames")
    v.add_argument("--deaf-after", type=float, default=None,
                   help="s after which the device hears nothing (for --deaf-for s)")
    v.add_argument("--deaf-for", type=float, default=None, help="s (default: for good)")
    v.add_argument("--freeze-clock-after", type=float, default=None,
                   help="s after which the telemetry time stops advancing")
    v.add_argument("--nan-after", type=float, default=None,
                   help="s after which the telemetry current field is NaN")
    v.add_argument("--repeat-telemetry", type=int, default=1,
                   help="send every telemetry frame K times")
    v.add_argument("--replay-after", type=float, default=None,
                   help="s after which one 2 s old telemetry frame is sent again")
    v.add_argument("--delay-telemetry-after", type=float, default=None,
                   help="s after which telemetry is held back --delay-telemetry s")
    v.add_argument("--delay-telemetry", type=float, default=0.0, help="s")
    v.add_argument("--protocol-version", type=int, default=None,
                   help="speak another protocol version (a mismatched device)")
    v.add_argument("--truncate-after", type=float, default=None,
                   help="s after which one frame is cut after its header, then "
                        "--silence s of silence")
    v.add_argument("--silence", type=float, default=0.0, help="s")
    v.add_argument("--seed", type=int, default=0,
                   help="fault-injection seed (also the encoder noise's and S2's)")
    v.add_argument("--max-seconds", type=float, default=None, help="stop after S wall seconds")
    v.add_argument("--stats", default=None, help="write device counters (JSON) here on exit")
    v.set_defaults(func=run_device_cmd)

    r = sub.add_parser("hil-report", help="report of a hardware-loop log (markdown)",
                       description="Tracking error over time, loop rate and jitter, latency "
                                   "histograms, fault counts, and the same scenario in the "
                                   "simulator (plant twin + controller, ideal link) beside it.")
    r.add_argument("log", help="a log written by gimbal-jax hil --log")
    r.add_argument("--out", default=None, help="write the markdown here (default: stdout)")
    r.add_argument("--no-sim", action="store_true", help="skip the simulator comparison")
    r.add_argument("--json", action="store_true", help="print the figures as JSON")
    r.set_defaults(func=run_report_cmd)

    b = sub.add_parser("hil-bench", help="benchmark the hardware loop on virtual devices",
                       description="Sustained setpoint/telemetry rates, host compute and "
                                   "round-trip latency, the plant twin beside the simulator, "
                                   "fault injection and a vanishing port; writes markdown.")
    b.add_argument("--solver", required=True, help="exported solver artifact (.npz)")
    b.add_argument("--config", default=None, help="config YAML (default two_axis.yaml)")
    b.add_argument("--seconds", type=float, default=10.0, help="s per capacity run")
    b.add_argument("--out", default="reports/benchmarks/hil.md")
    b.add_argument("--stabilised-config", default=None,
                   help="the stabilised design run at its control rate against virtual-device "
                        "--firmware native --plant-impl native (default: configs/gimbal/"
                        "two_axis_stabilised.yaml; 'none' skips the row)")
    b.add_argument("--stabilised-gains", default=None,
                   help="its tuned gains (a config, gimbal-jax tune's tuned.yaml; default "
                        "reports/tune/tuned.yaml where it exists, else the config's own)")
    b.set_defaults(func=run_bench_cmd)

    g = sub.add_parser("hil-spec", help="write the protocol specification and golden vectors",
                       description="docs/protocol.md (the template's prose, every table and "
                                   "byte vector generated from the codec) and the golden-"
                                   "vector JSON; --check compares instead of writing.")
    g.add_argument("--out", default="docs/protocol.md", help="the specification (markdown)")
    g.add_argument("--golden", default=None,
                   help="the golden-vector JSON (default: the package's own file)")
    g.add_argument("--check", action="store_true",
                   help="exit 1 when the files differ from what the code generates")
    g.set_defaults(func=run_spec_cmd)

    c = sub.add_parser("hil-conformance", help="check a gimbal controller against the protocol",
                       description="Drives the device on --port through the conformance "
                                   "cases of docs/protocol.md (watchdog escalation, latched "
                                   "faults, ENABLE without a setpoint, partial frames, and with "
                                   "TEST_MODE resets, a frozen clock, NaN, a flood, a replay) "
                                   "and prints a pass/fail table with the evidence.  It enables "
                                   "the motors and moves each joint by up to 0.05 rad.  Exit "
                                   "status 1 when a case fails.")
    c.add_argument("--port", required=True,
                   help="anything pyserial opens: /dev/ttyACM0, socket://host:port, a pty")
    c.add_argument("--config", default=None, help="gimbal config YAML (default two_axis.yaml)")
    c.add_argument("--baud", type=int, default=None, help="default: hardware.serial_baud")
    c.add_argument("--cases", default=None, help="comma-separated case names (default: all)")
    c.add_argument("--json", action="store_true", help="print the results as JSON")
    c.set_defaults(func=run_conformance_cmd)


def run_spec_cmd(args) -> int:
    from ..hil import spec

    want = {args.out: spec.render(), str(args.golden or spec.GOLDEN): spec.golden_json()}
    for path, text in want.items():
        if not os.path.isdir(os.path.dirname(os.path.abspath(path))):
            raise UserError(f"{path}: folder does not exist")
    if args.check:
        stale = [p for p, t in want.items()
                 if not os.path.isfile(p) or open(p, encoding="utf-8").read() != t]
        for p in stale:
            print(f"hil-spec: {p} differs from the code (regenerate: gimbal-jax hil-spec)",
                  file=sys.stderr)
        return 1 if stale else 0
    for path, text in want.items():
        tmp = path + ".tmp"
        with open(tmp, "w", encoding="utf-8") as fh:
            fh.write(text)
        os.replace(tmp, path)
        print(f"wrote {path}")
    return 0


def run_conformance_cmd(args) -> int:
    from ..components.plant_arrays import encoder_decoding
    from ..conformance import suite as cf
    from ..runtime.kinematics import chain_arrays_from_config

    cfg = _config(args.config)
    baud = args.baud if args.baud is not None else int(cfg.hardware.serial_baud)
    cases = None
    if args.cases:
        cases = [c.strip() for c in args.cases.split(",") if c.strip()]
        bad = [c for c in cases if c not in cf.CASES]
        if bad:
            raise UserError(f"--cases: unknown {', '.join(bad)}; expected some of "
                            f"{', '.join(cf.CASES)}")
    from ..hil.link import SerialLink
    from types import SimpleNamespace

    link = SerialLink(SimpleNamespace(port=args.port, baud=baud))
    limits = chain_arrays_from_config(cfg.gimbal)["limits"]
    config_note(cfg, args.config or default_config_path(), ("gimbal", "hardware"))
    results = cf.run_suite(link, encoder_decoding(cfg), limits, cases,
                           chain=chain_arrays_from_config(cfg.gimbal))
    if args.json:
        print_json({"port": args.port, "cases": results,
                    "passed": sum(r["result"] == "pass" for r in results),
                    "failed": sum(r["result"] == "fail" for r in results),
                    "skipped": sum(r["result"] == "skipped" for r in results)})
    else:
        print(cf.table(results))
    return 1 if any(r["result"] == "fail" for r in results) else 0


def _finite(name, value, lo, hi):
    if not (isinstance(value, (int, float)) and math.isfinite(value) and lo < value <= hi):
        raise UserError(f"{name} {value!r}: expected a number in ({lo:g}, {hi:g}]")
    return float(value)


#: the config sections each command reads, for the one-line note on those a file left
#: out (``config_note``, printed once the inputs are checked, just before the work, as
#: ``simulate`` does): the host loop decodes the hardware's encoders on the gimbal's chain
#: and sends the controller's gains; the device also runs the plant
HOST_USES = ("gimbal", "hardware", "controller")
DEVICE_USES = ("gimbal", "hardware", "plant", "controller")


def _config(path, *, bodies=False):
    """The config at ``path`` (default two_axis.yaml); with ``bodies`` (a command that
    runs the plant) default bodies on another gimbal are refused (``check_sound_defaults``)."""
    from ..config import load_config

    file = path or default_config_path()
    cfg = load_config(file)
    if bodies:
        from ..config.sections import check_sound_defaults
        check_sound_defaults(cfg, file)
    return cfg


def _load_solver(path, cfg):
    from ..runtime import load_solver
    from ..runtime.kinematics import chain_arrays_from_config

    if not os.path.exists(path):
        raise UserError(f"--solver {path}: file not found (make one with gimbal-jax export)")
    return load_solver(path, chain_arrays_from_config(cfg.gimbal))


def run_hil_cmd(args) -> int:
    from ..components.plant_arrays import encoder_decoding
    from ..hil import host as hil
    from ..names import TRAJECTORIES

    _scenario("--scenario", args.scenario)
    phase = _finite("--phase", args.phase, -1e6, 1e6)
    if args.trajectory not in TRAJECTORIES:
        import difflib
        hint = difflib.get_close_matches(args.trajectory, TRAJECTORIES, n=1)
        extra = f" (did you mean {hint[0]!r}?)" if hint else ""
        raise UserError(f"--trajectory {args.trajectory!r}: unknown{extra}; expected one of "
                        f"{', '.join(TRAJECTORIES)}")
    duration = _finite("--duration", args.duration, 0.0, 24 * 3600.0)
    ik_rate = _finite("--ik-rate", args.ik_rate, 0.0, 1000.0)
    slew = _finite("--max-slew", args.max_slew, 0.0, 100.0)
    reconnect = _finite("--reconnect-timeout", args.reconnect_timeout, -1e-9, 3600.0)
    tel_timeout = _finite("--telemetry-timeout", args.telemetry_timeout, 0.0, 60.0)
    cfg = _config(args.config)
    baud = args.baud if args.baud is not None else int(cfg.hardware.serial_baud)
    if baud <= 0:
        raise UserError(f"--baud {baud}: expected a positive integer")
    solver = _load_solver(args.solver, cfg)
    if args.log:
        folder = os.path.dirname(os.path.abspath(args.log))
        if not os.path.isdir(folder):
            raise UserError(f"--log {args.log}: folder {folder} does not exist")
    kind, gains = _gains(cfg, args.gains)
    opts = hil.HilOptions(port=args.port, trajectory=args.trajectory, duration_s=duration,
                          ik_rate_hz=ik_rate, log_path=args.log, baud=baud,
                          max_slew_rad_s=slew, reconnect_timeout_s=reconnect,
                          telemetry_timeout_s=tel_timeout, on_reset=args.on_reset,
                          status=sys.stderr.isatty(), controller=kind, phase_s=phase,
                          scenario=args.scenario, scenario_seed=args.scenario_seed,
                          gains=None if args.no_gains else gains,
                          onboard_ik=args.onboard_ik)
    header = {"config": os.path.abspath(args.config or default_config_path()),
              "effective_config": _effective(cfg),
              "gains_file": os.path.abspath(args.gains) if args.gains else None,
              "controller": {"kind": kind, "gains": gains,
                             "predictor": cfg.controller.predictor,
                             "sent": not args.no_gains},
              "solver": os.path.abspath(args.solver),
              "solver_sha256": _sha256(args.solver),
              "solver_name": solver.name, "solver_params": solver.params}
    config_note(cfg, args.config or default_config_path(), HOST_USES)
    summary, error = hil.run_hil(opts, solver, encoder_decoding(cfg), header)
    if args.json:
        print_json(summary)
    else:
        _print_summary(summary)
    if error is not None:
        # "motors disabled" only when the DISABLE was acknowledged (else the error
        # itself says "DISABLE not confirmed")
        raise UserError(f"{error}; motors disabled" if summary["disable_confirmed"]
                        else str(error))
    return 0


def _scenario(flag, name):
    """A disturbance the device can play (none, S1, S2, S3), else one line."""
    from ..names import SCENARIOS

    ok = [x for x in SCENARIOS if x != "base"]
    if name == "base":
        raise UserError(f"{flag} base: a moving platform is not a torque the device's plant "
                        f"twin plays; expected one of {', '.join(ok)}")
    if name not in ok:
        import difflib
        lower = {x.lower(): x for x in ok}
        hint = difflib.get_close_matches(name.lower(), list(lower), n=1)
        extra = f" (did you mean {lower[hint[0]]!r}?)" if hint else ""
        raise UserError(f"{flag} {name!r}: unknown{extra}; expected one of {', '.join(ok)}")
    return name


def _gains(cfg, tuned_path):
    """(kind, {name: [floats]}): the config's controller gains as simulate builds them,
    with --gains' over them."""
    from ..twin.gimbal import controller_gains

    tuned = None
    if tuned_path:
        if not os.path.isfile(tuned_path):
            raise UserError(f"--gains {tuned_path}: file not found (gimbal-jax tune writes "
                            f"DIR/tuned.yaml)")
        tuned = _config(tuned_path)
    try:
        kind, g = controller_gains(cfg, tuned)
    except ValueError as e:
        raise UserError(f"--gains {tuned_path}: {e}") from None
    return kind, {k: [float(x) for x in v] for k, v in g.items()}


def _effective(cfg) -> dict:
    """The config as loaded, every default filled in (JSON-safe)."""
    import dataclasses
    import json

    try:
        d = dataclasses.asdict(cfg)
    except TypeError:
        d = getattr(cfg, "__dict__", {})
    return json.loads(json.dumps(d, default=str))


def _sha256(path) -> str:
    import hashlib

    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


def _print_summary(s):
    e = s["los_error_deg"]
    fmt = lambda x, f=".4f": "n/a" if x is None else format(x, f)
    print(f"hil · {s['trajectory']} · {s['duration_s']:g} s · {s['stopped']}")
    print(f"  LOS error        mean {fmt(e['mean'])} deg, p95 {fmt(e['p95'])} deg")
    print(f"  rates            setpoints {fmt(s['setpoint_rate_hz'], '.1f')} Hz, telemetry "
          f"{fmt(s['telemetry_rate_hz'], '.0f')} Hz")
    print(f"  link             {s['telemetry_samples']} samples, {s['crc_errors']} CRC errors, "
          f"{s['resyncs']} resyncs, {s['sequence_gaps']} gaps, {s['reconnects']} reconnects")
    print(f"  safety           {s['out_of_limit_commands']} out-of-limit commands, "
          f"{s['faults']} faults, {s['unexpected_holds']} unexpected holds, "
          f"{s['resets']} resets, {s['unconfirmed_commands']} unconfirmed commands")
    print(f"  trust            {s['bad_headers']} bad headers, {s['duplicate_frames']} "
          f"duplicate + {s['replayed_frames']} replayed + {s.get('late_frames', 0)} late "
          f"frames, {s['stale_frames']} stale")
    print("  motors           " + ("disabled (acknowledged)" if s["disable_confirmed"]
                                  else "DISABLE not confirmed"))
    print(f"  latency          compute p50 {fmt(s['host_compute_ms']['p50'], '.3f')} ms, "
          f"round trip p50 {fmt(s['round_trip_ms']['p50'], '.2f')} ms")
    if s["log"]:
        print(f"  log              {s['log']}")


def run_device_cmd(args) -> int:
    from ..hil.server import Faults, VirtualDevice, write_stats
    from ..twin.gimbal import KinematicPlant, PlantTwin

    speed = _finite("--speed", args.speed, 0.0, 1000.0)
    for name in ("corrupt_rate", "drop_rate"):
        v = getattr(args, name)
        if not (math.isfinite(v) and 0.0 <= v <= 1.0):
            raise UserError(f"--{name.replace('_', '-')} {v!r}: expected a fraction in [0, 1]")
    for name in ("jitter_ms", "disconnect_after", "reconnect_after", "stuck_encoder_after",
                 "max_seconds", "reset_after", "deaf_after", "deaf_for", "freeze_clock_after",
                 "nan_after", "replay_after", "delay_telemetry_after", "delay_telemetry",
                 "truncate_after", "silence"):
        v = getattr(args, name)
        if v is not None and not (math.isfinite(v) and v >= 0):
            raise UserError(f"--{name.replace('_', '-')} {v!r}: expected a number ≥ 0")
    if args.substeps is not None and not 1 <= args.substeps <= 1000:
        raise UserError(f"--substeps {args.substeps}: expected 1 … 1000")
    if args.link and not os.path.isdir(os.path.dirname(os.path.abspath(args.link))):
        raise UserError(f"--link {args.link}: its folder does not exist")
    _scenario("--scenario", args.scenario)
    if args.scenario != "none" and args.plant == "kinematic":
        raise UserError(f"--scenario {args.scenario}: the kinematic plant (ideal actuators) "
                        f"feels no torque; use --plant twin")
    twin = args.plant == "twin"   # the kinematic plant (ideal actuators) has no bodies
    cfg = _config(args.config, bodies=twin)
    from ..twin.gimbal import controller_gains

    kind, gains = controller_gains(cfg)
    cls = KinematicPlant if args.plant == "kinematic" else PlantTwin
    rate = float(cfg.hardware.control_rate_hz)
    make, what = _firmware_factory(args.firmware, 1.0 / rate, gains, kind,
                                   args.stuck_encoder_after, args.solver, cfg)
    cls, plant_what = _plant_impl(args, cfg, cls)
    # the disturbance acts on the plant twin, so the native firmware (which only swaps
    # the controller) gets it as the python one does
    dist = {} if args.scenario == "none" else {"scenario": args.scenario,
                                               "scenario_seed": args.seed}
    plant = cls(cfg, substeps=args.substeps, seed=args.seed, **dist)
    fw = make(plant)
    keeps_up = _ticks_per_s(make(cls(cfg, substeps=args.substeps, seed=args.seed, **dist)))
    played = ("no disturbance" if args.scenario == "none" else
              f"disturbance {args.scenario} on the plant twin (seed {args.seed})")
    print(f"virtual-device: {what} over {plant_what}, {kind} controller at {rate:g} Hz (the "
          f"config's control "
          f"rate), gains from {args.config or default_config_path()}, {played}; this machine "
          f"steps "
          f"{keeps_up:.0f} periods per s" + (
              "" if keeps_up >= rate * speed else
              f": it does not keep up, device time runs at about "
              f"{keeps_up / rate:.2f}x real time" + (
                  " (simulated clock)" if args.plant == "twin" else
                  " (periods are skipped, FLAG_OVERRUN)")), file=sys.stderr, flush=True)
    for name in ("lose_faults", "lose_acks"):
        if getattr(args, name) < 0:
            raise UserError(f"--{name.replace('_', '-')}: expected a count ≥ 0")
    if not 1 <= args.repeat_telemetry <= 100:
        raise UserError(f"--repeat-telemetry {args.repeat_telemetry}: expected 1 … 100")
    from ..hil.protocol import PROTOCOL_VERSION
    faults = Faults(args.corrupt_rate, args.drop_rate, args.jitter_ms, args.disconnect_after,
                    args.reconnect_after, args.stuck_encoder_after, args.seed,
                    reset_after_s=args.reset_after, reset_reenumerate=args.reset_reenumerate,
                    lose_faults=args.lose_faults, lose_acks=args.lose_acks,
                    deaf_after_s=args.deaf_after,
                    deaf_for_s=math.inf if args.deaf_for is None else args.deaf_for,
                    freeze_clock_after_s=args.freeze_clock_after, nan_after_s=args.nan_after,
                    repeat_telemetry=args.repeat_telemetry, replay_after_s=args.replay_after,
                    delay_telemetry_after_s=args.delay_telemetry_after,
                    delay_telemetry_s=args.delay_telemetry,
                    protocol_version=args.protocol_version or PROTOCOL_VERSION,
                    truncate_after_s=args.truncate_after, silence_s=args.silence)
    # the plant twin may step slower than real time on a small machine: its clock is then
    # simulated (INFO clock scale 0); the kinematic plant keeps real time (skips periods)
    config_note(cfg, args.config or default_config_path(), DEVICE_USES if twin else HOST_USES)
    dev = VirtualDevice(fw, speed=speed, faults=faults, link=args.link, max_s=args.max_seconds,
                        simulated_clock=args.plant == "twin")
    dev.install_signal_handlers()
    path = dev.open()
    print(path, flush=True)
    try:
        stats = dev.serve()
    finally:
        dev.close()
        if args.stats:
            write_stats(args.stats, dev.stats, fw)
    print(f"virtual-device: {stats.ticks} ticks in {stats.wall_s:.2f} s "
          f"({stats.ticks / max(stats.wall_s, 1e-9):.0f}/s), {stats.telemetry_sent} telemetry "
          f"frames, {stats.corrupted_frames} corrupted, {stats.dropped_bytes} bytes dropped"
          + (f", {stats.stalled_telemetry} stalled (a pause inside the frame past the host's "
             f"wait: this process starved of CPU, or the host far behind)"
             if stats.stalled_telemetry else ""), file=sys.stderr)
    return 0


def _plant_impl(args, cfg, cls):
    """(plant class, a phrase naming it) for --plant-impl: the native port of the twin
    where asked for (or, with auto, where --firmware native runs and the port covers the
    plant; a fallback to NumPy is said on stderr).  Built here, before the port opens: a
    build that cannot be made, or a plant the port does not cover, is one line."""
    impl = args.plant_impl
    if args.plant == "kinematic":
        if impl == "native":
            raise UserError("--plant-impl native: the kinematic plant (ideal actuators) has "
                            "no dynamics to run; use --plant twin")
        return cls, "ideal actuators"
    if impl == "numpy" or (impl == "auto" and args.firmware != "native"):
        return cls, "the NumPy plant twin"
    import functools

    from ..firmware.native import FirmwareBuildError
    from ..firmware import native_plant as NP
    from ..twin.plant import params_from_config

    p = params_from_config(cfg)
    if args.substeps is not None:   # as PlantTwin applies the override
        p["substeps"] = args.substeps
        p["rigid_every"] = _divisor(int(p.get("rigid_every", 1)), args.substeps)
    why = NP.unsupported(p)
    try:
        lib = None if why else NP.load_plant()
    except FirmwareBuildError as e:
        why = str(e)
    if why is None:
        return (functools.partial(NP.NativePlantTwin, library=lib.path),
                f"the plant twin in native code ({os.path.basename(lib.path)})")
    if impl == "native":
        raise UserError(f"--plant-impl native: {why}; use --plant-impl numpy")
    print(f"virtual-device: the native plant does not run here ({why}): the NumPy plant "
          f"twin instead", file=sys.stderr, flush=True)
    return cls, "the NumPy plant twin"


def _divisor(r, k):
    """The largest divisor of k not above r (PlantTwin's rigid_every under --substeps)."""
    r = min(r, k)
    while k % r:
        r -= 1
    return r


def _firmware_factory(name, dt, gains, kind, stuck_after, solver_path=None, cfg=None):
    """(plant -> firmware, a phrase naming it) for --firmware; the native core is built
    (or found built) here, before the port opens: a build that cannot be made is one line.
    ``solver_path``: --solver, the artifact the device solves SET_TARGET with (on-board
    IK; None: not offered)."""
    from .. import GimbalJaxError
    from ..firmware import onboard
    from ..runtime.kinematics import chain_arrays_from_config

    chain = chain_arrays_from_config(cfg.gimbal) if solver_path else None
    ik = ", on-board IK with the solver of " + solver_path if solver_path else ""
    if name == "native":
        from ..firmware.native import FirmwareBuildError
        from ..firmware.virtual import NativeFirmware, load_core

        try:
            core = load_core()
        except FirmwareBuildError as e:
            raise UserError(f"--firmware native: {e}") from None
        try:
            solver = onboard.native_solver(solver_path, core, chain) if solver_path else None
        except GimbalJaxError as e:
            raise UserError(str(e)) from None
        return (lambda plant: NativeFirmware(plant, dt=dt, library=core.path, controller=kind,
                                             gains=gains, stuck_encoder_after_s=stuck_after,
                                             solver=solver),
                f"native firmware (the C++ core, {os.path.basename(core.path)}{ik})")
    from ..hil.device import Firmware

    try:
        solver = onboard.device_solver(solver_path, chain) if solver_path else None
    except GimbalJaxError as e:
        raise UserError(str(e)) from None
    return (lambda plant: Firmware(plant, dt=dt, gains=gains, controller=kind,
                                   stuck_encoder_after_s=stuck_after, solver=solver),
            f"python firmware (hil/device.py{ik})")


def _ticks_per_s(fw) -> float:
    """Control periods per wall second this machine steps ``fw`` (a scratch firmware,
    enabled, holding, a HEARTBEAT every 20 ms of device time: 0.2 s of device time)."""
    import time

    from ..hil import protocol as pr
    from ..hil import timing as T

    fw.receive(pr.command(pr.ENABLE, 1))
    k = max(20, int(0.2 / fw.dt))
    every = max(1, int(round(T.HEARTBEAT_S / fw.dt)))
    c0 = time.perf_counter()
    for i in range(k):
        if i % every == 0:
            fw.receive(pr.command(pr.HEARTBEAT, 2 + i))
        fw.tick()
    return k / max(time.perf_counter() - c0, 1e-9)


def run_report_cmd(args) -> int:
    from ..hil.report import build_report

    if not os.path.isfile(args.log):
        raise UserError(f"{args.log}: no such log file")
    if args.out and not os.path.isdir(os.path.dirname(os.path.abspath(args.out))):
        raise UserError(f"--out {args.out}: folder does not exist")
    try:
        rep, md = build_report(args.log, simulate=not args.no_sim)
    except (ValueError, KeyError, OSError) as e:
        raise UserError(f"{args.log}: cannot report ({e})") from None
    traces = {"hil": rep.pop("trace"), "sim": (rep.get("simulation") or {}).pop("trace", None)}
    if args.json:
        print_json(rep)
    elif args.out:
        figs = _figures(traces, os.path.splitext(args.out)[0])
        if figs:
            md += "\n## Figures\n\n" + "".join(
                f"![{what}]({os.path.basename(p)})\n\n" for what, p in figs)
        with open(args.out, "w") as fh:
            fh.write(md)
        print(f"wrote {args.out}" + "".join(f", {p}" for _, p in figs))
    else:
        sys.stdout.write(md)
    return 0


def run_bench_cmd(args) -> int:
    from ..bench.hil import run_benchmark

    seconds = _finite("--seconds", args.seconds, 0.0, 600.0)
    cfg_path = args.config or default_config_path()
    cfg = _config(cfg_path, bodies=True)
    _load_solver(args.solver, cfg)
    config_note(cfg, cfg_path, DEVICE_USES)
    from ..base import shipped_path

    stab = args.stabilised_config or shipped_path("configs", "gimbal",
                                                  "two_axis_stabilised.yaml")
    stab_gains = args.stabilised_gains
    if stab == "none":
        stab = stab_gains = None
    else:
        _config(stab, bodies=True)
        if stab_gains is None and os.path.isfile(os.path.join("reports", "tune", "tuned.yaml")):
            stab_gains = os.path.join("reports", "tune", "tuned.yaml")
        if stab_gains is not None:
            if not os.path.isfile(stab_gains):
                raise UserError(f"--stabilised-gains {stab_gains}: file not found")
            _gains(_config(stab), stab_gains)
    run_benchmark(args.solver, cfg_path, args.out, seconds,
                  progress=lambda m: print(m, file=sys.stderr), stabilised_config=stab,
                  gains_path=stab_gains)
    print(f"wrote {args.out}")
    return 0


def _figures(traces, stem):
    """PNG figures next to the report: tracking error over time (hardware loop and
    simulator), latency histograms.  [(title, path)]; none without matplotlib."""
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return []
    out = []
    h, sim = traces["hil"], traces["sim"]
    fig, ax = plt.subplots(figsize=(7, 3.2))
    ax.plot(h["t"], h["err_deg"], lw=0.8, label="hardware loop (device-reported angles)")
    if sim:
        ax.plot(sim["t"], sim["err_deg"], lw=0.8, alpha=0.8, label="simulator, same scenario")
    ax.set_xlabel("trajectory time (s)")
    ax.set_ylabel("LOS error (deg)")
    ax.set_title("Tracking error over time")
    ax.legend(fontsize=8)
    fig.tight_layout()
    p = f"{stem}_error.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    out.append(("tracking error over time", p))
    fig, axes = plt.subplots(1, 2, figsize=(7, 3.0))
    for ax, key, title in ((axes[0], "compute_ms", "host compute per setpoint"),
                           (axes[1], "rtt_ms", "round trip")):
        vals = h[key]
        if vals:
            ax.hist(vals, bins=40)
        ax.set_xlabel("ms")
        ax.set_ylabel("count")
        ax.set_title(title)
    fig.suptitle("Latency")
    fig.tight_layout()
    p = f"{stem}_latency.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    out.append(("latency histograms", p))
    return out
