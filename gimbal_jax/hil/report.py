"""Report of a hardware-loop log (``gimbal-jax hil-report LOG``), no JAX.

Markdown with: the tracking error over time (0.25 s bins), the loop rate and its
jitter (setpoints and telemetry, host clock), histograms of the host compute time
and of the round trip (SET_POINT sent → first telemetry echoing it), the fault
counts, and the same scenario in the simulator (:func:`gimbal_jax.hil.reference.simulate_reference`:
the same planner, firmware, plant twin and controller over an ideal link) beside it.
"""
from __future__ import annotations

import math
import os

import numpy as np

from .log import LOG_FORMAT, read_log

__all__ = ["build_report", "telemetry_traces"]


def _stats(a):
    a = np.asarray(a, float)
    if not a.size:
        return {"n": 0, "mean": None, "p50": None, "p95": None, "p99": None, "max": None}
    return {"n": int(a.size), "mean": float(a.mean()), "p50": float(np.percentile(a, 50)),
            "p95": float(np.percentile(a, 95)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def _rate(times):
    t = np.asarray(times, float)
    if t.size < 3:
        return {"rate_hz": None, "interval_ms": _stats([]), "jitter_ms": None}
    d = np.diff(t) * 1e3
    return {"rate_hz": float((t.size - 1) / (t[-1] - t[0])), "interval_ms": _stats(d),
            "jitter_ms": float(d.std())}


def _hist(values, bins=10):
    a = np.asarray(values, float)
    if not a.size:
        return "(no samples)\n"
    hi = float(np.percentile(a, 99.5))
    lo = float(a.min())
    if hi <= lo:
        hi = lo + 1e-3
    edges = np.linspace(lo, hi, bins + 1)
    counts, _ = np.histogram(np.clip(a, lo, hi), edges)
    width = 40
    top = max(int(counts.max()), 1)
    lines = []
    for k, c in enumerate(counts):
        label = f"{edges[k]:8.3f} – {edges[k + 1]:8.3f}"
        if k == bins - 1 and a.max() > hi:
            label += "+"
        lines.append(f"    {label:22s} {'#' * int(round(width * c / top)):40s} {c}")
    return "\n".join(lines) + "\n"


def _fmt(x, f=".4f"):
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, f)


def _last_run(path: str):
    """(records, header, options) of the last run in the log at ``path``."""
    recs = [r for r in read_log(path) if isinstance(r, dict)]
    heads = [i for i, r in enumerate(recs) if r.get("type") == "header"]
    recs = recs[heads[-1]:] if heads else recs  # the log is append-only: its last run
    header = next((r for r in recs if r.get("type") == "header"), None)
    if header is None or header.get("format") != LOG_FORMAT:
        raise ValueError(f"{path}: not a gimbal-jax hil log (no header record)")
    return recs, header, header.get("options", {})


def _tracking(rec, opts) -> bool:
    """A telemetry record of the tracking (what the report and the traces cover): the
    host scored it (``err_deg``), not recovering from a hold, inside [0, duration]."""
    return (rec.get("type") == "telemetry" and "err_deg" in rec and not rec.get("recovering")
            and 0.0 <= rec["t_traj"] <= opts.get("duration_s", math.inf))


def build_report(path: str, simulate: bool = True):
    """(figures dict, markdown) for the last run in the log at ``path``."""
    recs, header, opts = _last_run(path)
    summary = next((r for r in reversed(recs) if r.get("type") == "summary"), None)
    tel = [r for r in recs if r.get("type") == "telemetry"]
    track = [r for r in tel if _tracking(r, opts)]
    sps = [r for r in recs if r.get("type") == "command"
           and r.get("kind") in ("set_point", "set_target") and "t_traj" in r]  # on-board IK
    events = [r for r in recs if r.get("type") == "event"]
    err = np.array([r["err_deg"] for r in track])
    t = np.array([r["t_traj"] for r in track])
    bins = []
    if t.size:
        edges = np.arange(0.0, t.max() + 0.25, 0.25)
        for a in edges:
            m = (t >= a) & (t < a + 0.25)
            if m.any():
                bins.append({"t0": float(a), "mean": float(err[m].mean()),
                             "max": float(err[m].max())})
    kinds = {}
    for e in events:
        kinds[e["kind"]] = kinds.get(e["kind"], 0) + 1
    rep = {
        "log": os.path.abspath(path),
        "trajectory": opts.get("trajectory"), "duration_s": opts.get("duration_s"),
        "complete": summary is not None,
        "los_error_deg": _stats(err),
        "error_over_time": bins,
        "setpoints": _rate([r["t_host"] for r in sps]),
        "telemetry": _rate([r["t_host"] for r in track]),
        "device_clock": _rate([r["t_dev"] for r in track]),
        "host_compute_ms": _stats([r["compute_ms"] for r in sps if "compute_ms" in r]),
        "round_trip_ms": _stats([r["rtt_ms"] for r in tel if "rtt_ms" in r]),
        "events": kinds,
        "summary": summary,
        "trace": {"t": t.tolist(), "err_deg": err.tolist(),
                  "compute_ms": [r["compute_ms"] for r in sps if "compute_ms" in r],
                  "rtt_ms": [r["rtt_ms"] for r in tel if "rtt_ms" in r]},
    }
    sim = None
    if simulate and track:
        starts = [e.get("t_dev") for e in events if e.get("kind") == "tracking_start"]
        sim = _simulate(header, opts, starts[0] if starts else None)
        rep["simulation"] = sim
    return rep, _markdown(rep, header, sps, tel, sim)


def _joint_names(header, n: int) -> list:
    """The config's joint names, from the header's ``effective_config`` (gimbal-jax hil
    writes it), else None."""
    try:
        names = [j["name"] for j in header["effective_config"]["gimbal"]["joints"]]
    except (KeyError, TypeError):
        return None
    return names if len(names) == n else None


def _vector(rec, key, n, path, k):
    """rec[key] as (n,) float64 (null → NaN), or ValueError naming the record."""
    v = rec.get(key)
    if not isinstance(v, list) or len(v) != n or not all(
            x is None or (isinstance(x, (int, float)) and not isinstance(x, bool)) for x in v):
        raise ValueError(f"{path}: record {k} of its last run: {key} is {v!r:.60}, "
                         f"expected {n} numbers")
    return np.array([np.nan if x is None else x for x in v], np.float64)


def telemetry_traces(path: str) -> dict:
    """The last run's tracking telemetry (the records the report scores, 1 kHz from the
    device) as time series, for ``gimbal-jax report LOG --csv`` (cli/traces.py names the
    columns), NumPy only.

    Returns ``{"t_s": (T,) trajectory time, "joints": names or None, "signals": {...}}``
    with signals (T, n) unless noted: ``q_enc`` rad (the device's encoder counts decoded
    as logged), ``q_cmd`` rad (the reference the protocol defines from the SET_POINT the
    telemetry says was applied, ``sp_seq``: protocol.setpoint_reference over the control
    period before the sample, clamped to the device's joint limits;
    NaN where that setpoint is not in the log or, a homing setpoint with a rate, its
    time is not), ``gyro`` rad/s (the joint-rate field; None unless every sample has
    FLAG_GYRO), ``v`` V (the device's commanded voltage), ``i`` A (its current) and
    ``los_error_enc`` (T,) deg (the host's LOS error from the encoder angles).  A record
    that is not what the host writes raises ValueError naming it."""
    from . import protocol as pr
    from .timing import EXTRAPOLATE_S

    recs, header, opts = _last_run(path)
    info = next((r for r in reversed(recs) if r.get("type") == "event"
                 and r.get("kind") == "info"), {})
    lim = np.asarray(header.get("joint_limits_rad") or [], np.float64)
    n = int(info.get("n") or len(lim))
    if n <= 0:
        raise ValueError(f"{path}: the log names no joint count (no INFO event, no "
                         f"joint_limits_rad in its header)")
    lo = np.asarray(info.get("limit_lo", lim[:, 0] if lim.size else [-np.inf] * n), float)
    hi = np.asarray(info.get("limit_hi", lim[:, 1] if lim.size else [np.inf] * n), float)
    rate = info.get("control_rate_hz")
    dt = 1.0 / float(rate) if rate else None
    extrapolate = float((header.get("timing") or {}).get("EXTRAPOLATE_S", EXTRAPOLATE_S))
    sps = {}                                  # SET_POINT sequence → (q, qd, t_traj)
    rows = {k: [] for k in ("t", "q_enc", "q_cmd", "gyro", "v", "i", "err", "flags")}
    for k, r in enumerate(recs):
        if r.get("type") == "command" and r.get("kind") == "set_point" and "seq" in r:
            sps[r["seq"]] = (_vector(r, "q", n, path, k), _vector(r, "qd", n, path, k),
                             r.get("t_traj"))
            continue
        if not _tracking(r, opts):
            continue
        t = r["t_traj"]
        if not isinstance(t, (int, float)) or not isinstance(r["err_deg"], (int, float)):
            raise ValueError(f"{path}: record {k} of its last run: t_traj / err_deg not "
                             f"numbers")
        rows["t"].append(float(t))
        rows["err"].append(float(r["err_deg"]))
        rows["q_enc"].append(_vector(r, "q", n, path, k))
        rows["gyro"].append(_vector(r, "gyro", n, path, k))
        rows["v"].append(_vector(r, "voltage", n, path, k))
        rows["i"].append(_vector(r, "current", n, path, k))
        rows["flags"].append(int(r.get("flags") or 0))
        ref = np.full(n, np.nan)
        sp = sps.get(r.get("sp_seq"))
        if sp is not None and dt is not None:
            q, qd, t_sp = sp
            if t_sp is not None:     # the device's age of the setpoint when it computed
                ref = np.clip(pr.setpoint_reference(q, qd, t - dt - t_sp, extrapolate)[0],
                              lo, hi)
            elif not np.any(qd):     # a homing setpoint at rest: its time does not matter
                ref = np.clip(q, lo, hi)
        rows["q_cmd"].append(ref)
    if not rows["t"]:
        raise ValueError(f"{path}: no tracking telemetry in its last run")
    stack = lambda key: np.stack(rows[key])
    gyro_ok = all(f & pr.FLAG_GYRO for f in rows["flags"])
    return {"t_s": np.asarray(rows["t"], np.float64), "joints": _joint_names(header, n),
            "signals": {"q_enc": stack("q_enc"), "q_cmd": stack("q_cmd"),
                        "gyro": stack("gyro") if gyro_ok else None, "v": stack("v"),
                        "i": stack("i"), "los_error_enc": np.asarray(rows["err"])}}


def _simulate(header, opts, t0_dev=None):
    """The reference run of the log's scenario (its trajectory, phase and the
    disturbance the device played, aligned on the device's plant clock at the
    tracking start ``t0_dev``, s)."""
    from ..config import load_config
    from ..runtime.solver import load_solver
    from ..twin.gimbal import PlantTwin
    from .device import Firmware
    from .reference import simulate_reference

    from ..twin.gimbal import controller_gains

    cfg = load_config(header["config"])
    solver = load_solver(header["solver"])
    kind, gains = controller_gains(cfg)
    logged = header.get("controller") or {}
    if logged.get("sent") and logged.get("gains"):     # what the device was sent
        kind, gains = logged["kind"], {k: np.asarray(v, float) for k, v in logged["gains"].items()}
    scenario = opts.get("scenario", "none")
    fw = Firmware(PlantTwin(cfg, scenario=scenario, scenario_seed=opts.get("scenario_seed", 0)),
                  dt=1.0 / cfg.hardware.control_rate_hz, gains=gains, controller=kind)
    r = simulate_reference(solver, fw, opts["trajectory"], opts["duration_s"],
                           opts["ik_rate_hz"], opts["max_slew_rad_s"],
                           opts["limit_margin_rad"], phase_s=opts.get("phase_s", 0.0),
                           disturbance_t0_s=t0_dev if scenario != "none" else None,
                           backlash_gap_rad=header.get("initial_backlash_gap_rad"))
    return {"los_error_deg": r["los_error_deg"],
            "payload_los_error_deg": r["payload_los_error_deg"], "samples": len(r["err_deg"]),
            "scenario": scenario,
            "controller": kind, "differences": differences(header, cfg),
            "trace": {"t": r["t"][::5], "err_deg": r["err_deg"][::5]}}


def differences(header, cfg) -> list:
    """Each way this run's path differs from ``gimbal-jax simulate`` on the same config
    (scenario none, the same seed): one sentence each."""
    c = cfg.controller
    o = header["options"]
    out = [
        "plant: the device's own (a real gimbal; the virtual device steps the NumPy plant "
        "twin, or ideal actuators with --plant kinematic), not simulate's JAX plant model",
        f"setpoint predictor: simulate runs controller.predictor = {c.predictor!r}"
        + (" (the setpoint held)" if c.predictor in ("none", "hold") else "") + " between "
        f"the {o.get('ik_rate_hz', 50):g} Hz IK updates; over the link every SET_POINT carries "
        "q and its rate q̇ (a second IK 2 ms later) and the device extrapolates "
        "q + q̇ (t − t_sp) for at most 0.1 s (constant velocity; no q̈: the stabilised "
        "controller gets q̈_r = 0 and its reference governor supplies the acceleration)",
        "timing: the SET_POINT is stamped with the device time it is valid at (the link "
        "latency is compensated) and the device applies its voltage in the same period; "
        f"simulate delays the voltage by controller.computation_delay_s = "
        f"{c.computation_delay_s:g} s and the IK result by its --delay",
        "start: the host homes to the trajectory's pose at t = 0 and settles for "
        f"{o.get('settle_s', 0.2):g} s before tracking starts; simulate starts each seed's "
        "run from its own initial state and trajectory phase",
        "measure: the hardware loop's LOS error is computed from the device-reported "
        "encoder angles, so it compares with simulate's encoder_los_error_deg, not its "
        "los_error_deg (the payload's true line of sight, which differs from the "
        "encoder's by what lies between them: drive compliance, backlash, the encoder's "
        "resolution and delay)",
        "sensors: the virtual device's gyro is the twin's joint rate (no noise, bias or "
        "bandwidth)",
        disturbance_sentence(o),
    ]
    if c.kind == "stabilised":
        out.append("rate: the virtual device runs the config's control rate "
                   f"({cfg.hardware.control_rate_hz:g} Hz) on its own clock; where the machine "
                   "cannot keep up it says so at start and its device time runs slower "
                   "than real time (the host tracks the device clock)")
    return out


def disturbance_sentence(options: dict) -> str:
    """What the log says the device played on the structure (HilOptions.scenario, as
    declared to ``gimbal-jax hil --scenario``), one sentence for :func:`differences`."""
    sc = options.get("scenario", "none")
    if sc == "none":
        return ("disturbance: none declared for the hardware path (the simulator beside it "
                "plays none; simulate's --scenario is a torque on its plant)")
    return (f"disturbance: the device played {sc} (declared to gimbal-jax hil --scenario, not "
            f"checked over the link; the virtual device's plant twin plays it with "
            f"components/disturbances.py, the simulator's law, on its own clock from "
            f"power-up, S2 drawn with seed {options.get('scenario_seed', 0)}), so it falls "
            f"at trajectory time t − t₀ where t₀ is the device time tracking started; the "
            f"simulator beside it plays the same torque at the same trajectory time; "
            f"simulate plays it at run time t from its own start")


def _markdown(rep, header, sps, tel, sim):
    L = []
    s = rep["summary"] or {}
    L.append(f"# Hardware-loop report: {rep['trajectory']}, {rep['duration_s']} s\n")
    cut = "" if rep["complete"] else " (no summary record: the run was cut short)"
    L.append(f"- log: `{rep['log']}`{cut}")
    o = header["options"]
    L.append(f"- port: `{o.get('port')}`, IK {o.get('ik_rate_hz')} Hz, "
             f"solver `{header.get('solver')}`")
    if s:
        L.append(f"- stopped: {s.get('stopped')}")
    L.append("")
    e = rep["los_error_deg"]
    L.append("## Tracking error (LOS, device-reported angles vs. target)\n")
    L.append(f"mean {_fmt(e['mean'])}°, p95 {_fmt(e['p95'])}°, max {_fmt(e['max'])}° "
             f"over {e['n']} telemetry samples\n")
    L.append("| t (s) | mean (°) | max (°) |\n|---:|---:|---:|")
    for b in rep["error_over_time"]:
        L.append(f"| {b['t0']:.2f} | {b['mean']:.4f} | {b['max']:.4f} |")
    L.append("")
    L.append("## Loop rate and jitter (host clock)\n")
    L.append("| stream | rate (Hz) | interval p50 (ms) | p99 (ms) | max (ms) | jitter SD (ms) |")
    L.append("|---|---:|---:|---:|---:|---:|")
    for name in ("setpoints", "telemetry"):
        r = rep[name]
        iv = r["interval_ms"]
        L.append(f"| {name} | {_fmt(r['rate_hz'], '.1f')} | {_fmt(iv['p50'], '.3f')} | "
                 f"{_fmt(iv['p99'], '.3f')} | {_fmt(iv['max'], '.3f')} | "
                 f"{_fmt(r['jitter_ms'], '.3f')} |")
    dc = rep["device_clock"]
    tr = rep["telemetry"]
    if dc["rate_hz"] and tr["rate_hz"]:
        L.append(f"\nDevice time per host second: {tr['rate_hz'] / dc['rate_hz']:.3f} "
                 f"(1.0 = real time).")
    L.append("")
    L.append("## Latency\n")
    c, r = rep["host_compute_ms"], rep["round_trip_ms"]
    L.append(f"Host compute (IK + feed-forward + clamps + encode) per setpoint: p50 "
             f"{_fmt(c['p50'], '.3f')} ms, p99 {_fmt(c['p99'], '.3f')} ms\n")
    L.append("```\n" + _hist([x["compute_ms"] for x in sps if "compute_ms" in x]) + "```\n")
    L.append(f"Round trip (SET_POINT written → first telemetry echoing it): p50 "
             f"{_fmt(r['p50'], '.3f')} ms, p99 {_fmt(r['p99'], '.3f')} ms\n")
    L.append("```\n" + _hist([x["rtt_ms"] for x in tel if "rtt_ms" in x]) + "```\n")
    L.append("## Faults and link events\n")
    if s:
        L.append("| counter | value |\n|---|---:|")
        for k in ("telemetry_samples", "crc_errors", "resyncs", "bad_headers",
                  "partial_frames_dropped", "sequence_gaps", "missing_frames",
                  "duplicate_frames", "replayed_frames", "late_frames", "stale_frames",
                  "out_of_limit_commands", "reconnects", "resets", "faults", "unexpected_holds",
                  "nacks", "command_retries", "unconfirmed_commands", "disable_confirmed"):
            L.append(f"| {k} | {s.get(k)} |")
        L.append("")
    if rep["events"]:
        L.append("Events in the log: " + ", ".join(f"{k} × {v}" for k, v in
                                                   sorted(rep["events"].items())) + "\n")
    if sim:
        L.append("## Simulator beside it\n")
        L.append("Same planner, firmware, plant twin and controller, in lockstep over an "
                 "ideal link (no latency, no loss), starting at rest at the start pose and "
                 "settled there for 0.2 s, as the host loop does after homing.\n")
        L.append(f"Disturbance: {disturbance_sentence(o).split(': ', 1)[1]}.\n")
        he, se = rep["los_error_deg"], sim["los_error_deg"]
        L.append("| | mean LOS error (°) | p95 (°) | max (°) |\n|---|---:|---:|---:|")
        L.append(f"| simulator | {se['mean']:.4f} | {se['p95']:.4f} | {se['max']:.4f} |")
        L.append(f"| hardware loop | {_fmt(he['mean'])} | {_fmt(he['p95'])} | {_fmt(he['max'])} |")
        if he["mean"] is not None:
            L.append(f"\nSimulation → hardware loop: {se['mean']:.3f}° → {he['mean']:.3f}° "
                     f"(paper: 0.05° → 0.10°).\n")
        L.append(f"Controller: {sim.get('controller')} with the gains the host sent "
                 "(SET_GAINS, logged in the header), as `gimbal-jax simulate` builds them "
                 "from the same config.\n")
        L.append("### Where this path differs from `gimbal-jax simulate`\n")
        L.extend(f"- {d}" for d in sim.get("differences", []))
        L.append("")
    return "\n".join(L) + "\n"
