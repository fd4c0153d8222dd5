"""What a hardware-loop run counts, and the summary made of it (no JAX).

:class:`RunCounters` holds every count and sample the host loop keeps for its
summary (the loop's own state — clocks, the last measurement, the link — stays in
``host.py``); :func:`summarise` turns it into the summary record that ends the log
and that ``gimbal-jax hil`` prints.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

__all__ = ["RunCounters", "status_text", "summarise"]


@dataclass
class RunCounters:
    telemetry_samples: int = 0     #: telemetry frames decoded
    setpoints: int = 0             #: SET_POINT frames sent (homing included)
    targets: int = 0               #: SET_TARGET frames sent (on-board IK)
    heartbeats: int = 0            #: HEARTBEAT frames sent
    out_of_limit: int = 0          #: commands blocked by the outgoing limit check
    reconnects: int = 0            #: links re-established after a loss
    faults: int = 0                #: fault events (seen in telemetry state or a FAULT frame)
    fault_names: dict = field(default_factory=dict)   #: fault name -> count
    fault_frames: int = 0          #: FAULT frames received (a lost one hides no fault)
    holds: int = 0                 #: HOLDs the host did not ask for
    nacks: int = 0                 #: NACK frames received
    resets: int = 0                #: device resets seen (boot id changed)
    stale: int = 0                 #: telemetry frames older than STALE_AGE_S (not used)
    non_finite: int = 0            #: telemetry frames with a NaN/inf field
    pre_handshake: int = 0         #: frames read before INFO (queued by the device earlier)
    command_retries: int = 0       #: ENABLE/DISABLE/CLEAR_FAULT resent for want of an ACK
    unconfirmed: int = 0           #: commands never acknowledged within their deadline
    disable_confirmed: bool | None = None  #: the last DISABLE acknowledged (None: none sent)
    errors: list = field(default_factory=list)        #: LOS error samples while tracking, deg
    err_t: list = field(default_factory=list)         #: their trajectory times, s
    recovering: int = 0            #: tracking samples left out (recovering or not enabled)
    compute_ms: list = field(default_factory=list)    #: host IK + planning per setpoint, ms
    rtt_ms: list = field(default_factory=list)        #: setpoint -> echo in telemetry, ms
    track_wall: list = field(default_factory=lambda: [None, None])  #: tracking start/end, perf_counter s
    track_tel: int = 0             #: telemetry frames while tracking
    track_sp: int = 0              #: setpoints while tracking
    #: link events while draining what the device queued before the port was opened
    startup: dict = field(default_factory=lambda: {"sequence_gaps": 0, "missing_frames": 0,
                                                   "crc_errors": 0, "resyncs": 0})


def _pct(a, p):
    return float(np.percentile(a, p)) if len(a) else None


def summarise(n: RunCounters, opts, stopped: str, link_counters: dict, seqs, t_dev,
              t0_dev, device: dict | None = None) -> dict:
    """The summary record: LOS error stats (deg) over the tracking samples, rates (Hz,
    per wall second of tracking), every counter, latency percentiles (ms); ``stopped``
    says why the run ended."""
    e = np.asarray(n.errors, float)
    track_wall = ((n.track_wall[1] or time.perf_counter()) - n.track_wall[0]
                  if n.track_wall[0] else float("nan"))
    return {
        "trajectory": opts.trajectory,
        "duration_s": opts.duration_s,
        "ik_rate_hz": opts.ik_rate_hz,
        "stopped": stopped,
        "los_error_deg": {"mean": float(e.mean()) if e.size else None,
                          "p95": _pct(e, 95), "max": float(e.max()) if e.size else None},
        "setpoint_rate_hz": n.track_sp / track_wall if track_wall > 0 else None,
        "telemetry_rate_hz": n.track_tel / track_wall if track_wall > 0 else None,
        "device_time_per_wall_s": (t_dev - t0_dev) / track_wall
        if t0_dev is not None and track_wall > 0 else None,
        "telemetry_samples": n.telemetry_samples,
        "tracking_samples": int(e.size),
        "recovering_samples": n.recovering,
        "setpoints": n.setpoints,
        "targets": n.targets,
        "onboard_ik": bool(getattr(opts, "onboard_ik", False)),
        "heartbeats": n.heartbeats,
        "crc_errors": link_counters["crc_errors"],
        "resyncs": link_counters["resyncs"],
        "bad_headers": link_counters["bad_headers"],
        "partial_frames_dropped": link_counters["timeouts"],
        "sequence_gaps": seqs.gaps,
        "missing_frames": seqs.missing,
        "duplicate_frames": seqs.duplicates,
        "replayed_frames": seqs.replayed,
        "late_frames": seqs.late,
        "stale_frames": n.stale,
        "non_finite_frames": n.non_finite,
        "pre_handshake_frames": n.pre_handshake,
        "startup_link_events": n.startup,
        "out_of_limit_commands": n.out_of_limit,
        "reconnects": n.reconnects,
        "faults": n.faults,
        "fault_kinds": n.fault_names,
        "fault_frames": n.fault_frames,
        "unexpected_holds": n.holds,
        "nacks": n.nacks,
        "resets": n.resets,
        "command_retries": n.command_retries,
        "unconfirmed_commands": n.unconfirmed,
        "disable_confirmed": n.disable_confirmed,
        "device": device,
        "host_compute_ms": {"p50": _pct(n.compute_ms, 50), "p99": _pct(n.compute_ms, 99)},
        "round_trip_ms": {"p50": _pct(n.rtt_ms, 50), "p99": _pct(n.rtt_ms, 99)},
        "log": opts.log_path,
    }


def status_text(n: RunCounters, wall_s: float, t_dev, crc_errors: int) -> str:
    """The one-line live status (stderr, carriage return first)."""
    err = n.errors[-1] if n.errors else float("nan")
    rtt = n.rtt_ms[-1] if n.rtt_ms else float("nan")
    return (f"\r t_dev {t_dev or 0:7.2f} s  sp {n.setpoints / wall_s:5.1f} Hz"
            f"  tel {n.telemetry_samples / wall_s:6.0f} Hz  err {err:7.4f} deg"
            f"  crc {crc_errors}  rtt {rtt:5.2f} ms  ")
