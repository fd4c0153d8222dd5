"""Host side of the hardware loop (no JAX): the exported solver drives a gimbal over serial.

:func:`run_hil` opens a port (anything ``serial.serial_for_url`` opens: a device
path, ``socket://host:port``, a pseudo-terminal), homes the gimbal to the start
of the trajectory, then tracks it for ``duration_s`` of device time:

* every cycle it reads and logs the telemetry (1 kHz from the device);
* every 1/ik_rate s of device time it solves the IK of the trajectory's target at
  that time (and 2 ms later, for the rate feed-forward), clamps the command to the
  joint limits (less ``limit_margin``) and to ``max_slew``, and sends SET_POINT;
* a HEARTBEAT at least every 20 ms;
* on exit, a fault, Ctrl-C or a lost link it sends DISABLE (best effort);
* on (re)connecting it drains 0.1 s of what the device queued while nobody listened;
  link events in that window are counted apart (``startup_link_events``);
* a lost link (port error, or no telemetry for ``telemetry_timeout_s``) is logged,
  and the port reopened every 0.1 s; if it does not come back within
  ``reconnect_timeout_s``, :class:`LinkError` is raised (after the log and the
  summary are written).

The trajectory clock is the device's clock (telemetry ``t_us``), so a device
running slower or faster than real time is tracked consistently, and each
SET_POINT carries the device time it is valid at (the device extrapolates it with
the rate feed-forward, which compensates the link latency).

The log (:class:`JsonLog`) is JSON lines, append-only, flushed per record: a
``header`` (configuration, units), then ``telemetry``, ``command``, ``event``
records as they happen, and a final ``summary``.
"""
from __future__ import annotations

import math
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

from .. import GimbalJaxError
from ..components.plant_arrays import EncoderDecoding
from . import protocol as pr
from ..names import TRAJECTORIES
from ..runtime.kinematics import pointing_error
from .counters import RunCounters, status_text, summarise
from .link import LinkError, SerialLink
from .log import LOG_FORMAT, LOG_VERSION, UNITS, JsonLog, rounded as _r
from .planner import Planner, minimum_jerk, target_point

__all__ = ["DeviceFault", "HilOptions", "LinkError", "run_hil"]


class DeviceFault(GimbalJaxError):
    """The device reported a fault the loop cannot continue through."""


@dataclass
class HilOptions:
    port: str
    trajectory: str = "circular"
    duration_s: float = 5.0
    ik_rate_hz: float = 50.0
    log_path: str | None = None
    baud: int = 1_000_000
    max_slew_rad_s: float = 3.0
    limit_margin_rad: float = 1e-4
    heartbeat_s: float = 0.02
    telemetry_timeout_s: float = 0.5
    reconnect_timeout_s: float = 5.0
    drain_s: float = 0.1
    home_timeout_s: float = 20.0
    home_slew_rad_s: float = 0.5
    settle_s: float = 0.2
    home_tolerance_deg: float = 0.5
    recover_s: float = 0.5
    status: bool = False



class _Host:
    def __init__(self, opts: HilOptions, solver, decoding: EncoderDecoding, log: JsonLog):
        self.o = opts
        self.solver = solver
        self.decoding = decoding
        self.log = log
        self.link = SerialLink(opts)
        traj = TRAJECTORIES.index(opts.trajectory)
        self.planner = Planner(solver, traj, opts.ik_rate_hz, opts.max_slew_rad_s,
                               opts.limit_margin_rad)
        self.traj = traj
        self.t_start = time.perf_counter()
        self.seqs = pr.SeqTracker()
        self.n = RunCounters()       # what the summary reports
        self.sent_at = {}         # setpoint seq -> host time
        self.last_echo = None
        self.q_meas = None
        self.t_dev = None
        self.last_tel_wall = None
        self.t0_dev = None        # device time at trajectory t = 0
        self.next_ik = 0.0
        self.last_hb = -1.0
        self.last_hb_dev = -1.0
        self.recover_until = -1.0
        self.stopped = "completed"
        self.connecting = False
        self.dev_unwrap = 0
        self.last_status = 0.0

    def now(self):
        return time.perf_counter() - self.t_start

    # ---------------------------------------------------------------- sending
    def _command(self, kind, data, **extra):
        self.link.send(data)
        self.log.write({"type": "command", "kind": kind, "t_host": round(self.now(), 6),
                        **extra})

    def simple(self, msg_id):
        seq = self.link.next_seq()
        self._command(pr.MESSAGE_NAMES[msg_id].lower(), pr.command(msg_id, seq), seq=seq)
        if msg_id == pr.HEARTBEAT:
            self.n.heartbeats += 1

    def setpoint(self, t_traj):
        c0 = time.perf_counter()
        q, ff = self.planner.plan(t_traj, self.q_meas)
        t_us = int(round((self.t0_dev + t_traj) * 1e6))
        if self._send_setpoint(q, ff, t_us, c0=c0, t_traj=round(t_traj, 6)):
            self.n.track_sp += 1

    def _send_setpoint(self, q, ff, t_us, c0=None, **extra) -> bool:
        """Encode, check what leaves (float32) against the limits, send, log."""
        seq = self.link.next_seq()
        data = pr.set_point(seq, t_us, q, ff)
        sent = pr.decode_payload(pr.FrameDecoder().feed(data)[0])
        if not self.planner.in_limits(sent["q"], sent["qd"]):
            self.n.out_of_limit += 1
            self.log.write({"type": "event", "kind": "blocked_out_of_limit",
                            "t_host": round(self.now(), 6), "q": _r(sent["q"]),
                            "qd": _r(sent["qd"])})
            return False
        if c0 is not None:
            compute = (time.perf_counter() - c0) * 1e3
            self.n.compute_ms.append(compute)
            extra["compute_ms"] = round(compute, 4)
        self.sent_at[seq] = time.perf_counter()
        if len(self.sent_at) > 256:
            self.sent_at.pop(next(iter(self.sent_at)))
        self._command("set_point", data, seq=seq, q=_r(q), qd=_r(ff), **extra)
        self.n.setpoints += 1
        return True

    def disable(self, why):
        try:
            if self.link.ser is not None:
                # written, not drained: flush() is tcdrain, which blocks for good when the
                # device has stopped reading (a Ctrl-C must still end the run)
                self.simple(pr.DISABLE)
        except Exception:
            pass
        self.log.write({"type": "event", "kind": "motors_disabled", "reason": why,
                        "t_host": round(self.now(), 6)})

    # ---------------------------------------------------------------- receiving
    def poll(self):
        frames = self.link.read()
        for f in frames:
            gap = self.seqs.update(f.seq)
            useq = self.seqs.unwrapped(f.seq)
            if gap:
                self.log.write({"type": "event", "kind": "sequence_gap", "missing": gap,
                                "seq": useq, "t_host": round(self.now(), 6)})
            try:
                msg = pr.decode_payload(f)
            except pr.ProtocolError as e:
                self.log.write({"type": "event", "kind": "bad_payload", "detail": str(e),
                                "t_host": round(self.now(), 6)})
                continue
            if f.msg_id == pr.TELEMETRY:
                self._telemetry(msg, useq)
            elif f.msg_id == pr.FAULT:
                self.n.faults += 1
                name = pr.FAULT_NAMES.get(msg["code"], f"code {msg['code']}")
                self.n.fault_names[name] = self.n.fault_names.get(name, 0) + 1
                self.log.write({"type": "event", "kind": "fault", "code": msg["code"],
                                "name": name, "t_dev": msg["t_us"] * 1e-6,
                                "t_host": round(self.now(), 6)})
                if msg["code"] == pr.FAULT_WATCHDOG:
                    if self.connecting:
                        continue            # connect() enables once it is done
                    self.simple(pr.ENABLE)  # we are alive: resume
                    self.planner.restart(self.q_meas)
                    self.recover_until = (self.t_dev or 0.0) + self.o.recover_s
                else:
                    raise DeviceFault(f"device fault: {name}")
            elif f.msg_id in (pr.ACK, pr.NACK):
                if f.msg_id == pr.NACK:
                    self.n.nacks += 1
                self.log.write({"type": "event", "kind": pr.MESSAGE_NAMES[f.msg_id].lower(),
                                **{k: int(v) for k, v in msg.items()},
                                "t_host": round(self.now(), 6)})
        return frames

    def _telemetry(self, m, useq):
        now = time.perf_counter()
        t_dev = m["t_us"] * 1e-6
        if self.t_dev is not None and t_dev + 1000.0 < self.t_dev:  # u32 µs wrap
            self.dev_unwrap += 2 ** 32 * 1e-6
        t_dev += self.dev_unwrap
        self.t_dev = t_dev
        self.last_tel_wall = now
        q = self.decoding.angle(m["counts"])
        self.q_meas = q
        self.n.telemetry_samples += 1
        rtt = None
        if m["sp_seq"] != self.last_echo:
            self.last_echo = m["sp_seq"]
            t_sent = self.sent_at.pop(m["sp_seq"], None)
            if t_sent is not None:
                rtt = (now - t_sent) * 1e3
                self.n.rtt_ms.append(rtt)
        rec = {"type": "telemetry", "t_host": round(now - self.t_start, 6), "seq": useq,
               "t_dev": round(t_dev, 6), "flags": m["flags"], "sp_seq": m["sp_seq"],
               "counts": [int(c) for c in m["counts"]], "q": _r(q), "gyro": _r(m["gyro"], 5),
               "voltage": _r(m["voltage"], 4), "current": _r(m["current"], 5)}
        if self.t0_dev is not None:
            t = round(t_dev - self.t0_dev, 6)  # as logged, so the report selects the same
            err = math.degrees(pointing_error(self.solver.chain, q,
                                              target_point(self.traj, t)))
            rec["t_traj"] = t
            rec["err_deg"] = round(err, 6)
            if t_dev < self.recover_until or not m["flags"] & pr.FLAG_ENABLED:
                rec["recovering"] = True
                self.n.recovering += 1
            elif 0.0 <= t <= self.o.duration_s:
                self.n.errors.append(err)
                self.n.err_t.append(t)
            self.n.track_tel += 1
        if rtt is not None:
            rec["rtt_ms"] = round(rtt, 4)
        self.log.write(rec)

    # ---------------------------------------------------------------- phases
    def wait_telemetry(self, timeout):
        t_end = time.perf_counter() + timeout
        while time.perf_counter() < t_end:
            self.poll()
            if self.last_tel_wall is not None:
                return
        raise LinkError(f"no telemetry from {self.o.port!r} within {timeout:g} s "
                        f"(is a gimbal on that port?)")

    def connect(self, first: bool):
        if not first:
            self.recover_until = math.inf  # until re-enabled and settled
        self.connecting = True
        self.link.open()
        self.seqs.reset()
        self.last_tel_wall = None
        self.simple(pr.DISABLE)
        self.simple(pr.HEARTBEAT)
        g0, m0 = self.seqs.gaps, self.seqs.missing
        crc0, rs0 = self.link.counters()
        self.wait_telemetry(max(self.o.telemetry_timeout_s, 1.0))
        t_end = time.perf_counter() + self.o.drain_s
        while time.perf_counter() < t_end:  # whatever the device queued before we opened
            self.poll()
            if self.now() - self.last_hb >= self.o.heartbeat_s:
                self.simple(pr.HEARTBEAT)
                self.last_hb = self.now()
        crc1, rs1 = self.link.counters()
        self.n.startup = {k: self.n.startup[k] + v for k, v in (
            ("sequence_gaps", self.seqs.gaps - g0), ("missing_frames", self.seqs.missing - m0),
            ("crc_errors", crc1 - crc0), ("resyncs", rs1 - rs0))}
        self.seqs.gaps, self.seqs.missing = g0, m0
        self.link.crc_errors -= crc1 - crc0
        self.link.resyncs -= rs1 - rs0
        self.planner.restart(self.q_meas)
        self.simple(pr.ENABLE)
        self.connecting = False
        self.last_hb = self.now()
        if not first:
            self.recover_until = self.t_dev + self.o.recover_s

    def cycle(self):
        """One pass: read, heartbeat, setpoint when due."""
        self.poll()
        now = self.now()
        if self.last_tel_wall is not None and \
                time.perf_counter() - self.last_tel_wall > self.o.telemetry_timeout_s:
            raise LinkError(f"device on {self.o.port!r} stopped answering (no telemetry "
                            f"for {self.o.telemetry_timeout_s:g} s)")
        if now - self.last_hb >= self.o.heartbeat_s or (
                self.t_dev is not None and self.t_dev - self.last_hb_dev >= self.o.heartbeat_s):
            self.simple(pr.HEARTBEAT)
            self.last_hb = now
            self.last_hb_dev = self.t_dev if self.t_dev is not None else -1.0
        self.status_line()

    def home(self):
        """Move to the trajectory's start pose on a minimum-jerk profile (peak rate
        ``home_slew_rad_s``, with its rate feed-forward: steps and abrupt stops excite
        the drive's backlash), settle for ``settle_s``; the trajectory clock starts
        there."""
        goal = np.clip(self.planner.ik(0.0, self.q_meas), self.planner.lo, self.planner.hi)
        start = self.q_meas.copy()
        t_begin = self.t_dev
        span = max(float(np.max(np.abs(goal - start))), 1e-6)
        T = max(1.875 * span / min(self.o.home_slew_rad_s, self.planner.max_slew), 0.05)
        t_end = time.perf_counter() + self.o.home_timeout_s
        next_sp = self.t_dev
        tol = math.radians(self.o.home_tolerance_deg)
        arrived = None
        while True:
            self.cycle()
            if self.t_dev >= next_sp:
                s_ = min(max((self.t_dev - t_begin) / T, 0.0), 1.0)
                q, ff = minimum_jerk(start, goal, T, s_)
                q = np.clip(q, self.planner.lo, self.planner.hi)
                self._send_setpoint(q, ff, int(round(self.t_dev * 1e6)), phase="home")
                next_sp = self.t_dev + self.planner.period
                if s_ >= 1.0 and arrived is None and np.all(np.abs(self.q_meas - goal) < tol):
                    arrived = self.t_dev
            if arrived is not None and self.t_dev - arrived >= self.o.settle_s:
                break
            if time.perf_counter() > t_end:
                raise DeviceFault(
                    f"the gimbal did not reach the start pose within "
                    f"{self.o.home_timeout_s:g} s (error "
                    f"{np.degrees(np.max(np.abs(self.q_meas - goal))):.2f} deg)")
        self.planner.q_ik = goal
        self.planner.q_cmd = goal.copy()
        self.t0_dev = self.t_dev
        self.next_ik = 0.0
        self.n.track_wall[0] = time.perf_counter()
        self.log.write({"type": "event", "kind": "tracking_start", "t_dev": self.t_dev,
                        "t_host": round(self.now(), 6)})

    def track(self):
        while True:
            self.cycle()
            t = self.t_dev - self.t0_dev
            if t > self.o.duration_s:
                break
            if t >= self.next_ik:
                k = math.floor(t / self.planner.period + 1e-9)
                self.setpoint(k * self.planner.period)
                self.next_ik = (k + 1) * self.planner.period
        self.n.track_wall[1] = time.perf_counter()

    def reconnect(self, why: str):
        self.log.write({"type": "event", "kind": "link_lost", "detail": why,
                        "t_host": round(self.now(), 6)})
        self.disable(f"link lost: {why}")
        self.link.close()
        t_end = time.perf_counter() + self.o.reconnect_timeout_s
        last = why
        while time.perf_counter() < t_end:
            time.sleep(0.1)
            try:
                self.connect(first=False)
            except LinkError as e:
                last = str(e)
                self.link.close()
                continue
            self.n.reconnects += 1
            self.log.write({"type": "event", "kind": "reconnected",
                            "t_host": round(self.now(), 6), "t_dev": self.t_dev})
            return
        raise LinkError(f"link lost ({why}); the link did not come back within "
                        f"{self.o.reconnect_timeout_s:g} s (last: {last}); motors disabled")

    def status_line(self):
        if not self.o.status:
            return
        now = time.perf_counter()
        if now - self.last_status < 0.25:
            return
        self.last_status = now
        sys.stderr.write(status_text(self.n, now - self.t_start, self.t_dev,
                                     self.link.counters()[0]))
        sys.stderr.flush()

    def summary(self) -> dict:
        return summarise(self.n, self.o, self.stopped, self.link.counters(), self.seqs,
                         self.t_dev, self.t0_dev)


def run_hil(opts: HilOptions, solver, decoding: EncoderDecoding,
            header_extra: dict | None = None):
    """Run the loop; returns ``(summary, error)`` where error is None or the
    :class:`LinkError` / :class:`DeviceFault` that ended it (motors disabled)."""
    if opts.trajectory not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {opts.trajectory!r}")
    log = JsonLog(opts.log_path)
    log.write({"type": "header", "format": LOG_FORMAT, "version": LOG_VERSION,
               "options": asdict(opts), "joint_limits_rad": solver.chain["limits"].tolist(),
               "encoder": decoding.as_record(), "units": UNITS,
               "protocol_version": pr.PROTOCOL_VERSION, **(header_extra or {})})
    host = _Host(opts, solver, decoding, log)
    error = None
    try:
        try:
            host.connect(first=True)
        except LinkError as e:
            raise LinkError(str(e)) from None
        while True:
            try:
                if host.t0_dev is None:
                    host.home()
                host.track()
                break
            except LinkError as e:
                host.reconnect(str(e))
        host.disable("finished")
    except (LinkError, DeviceFault) as e:
        error = e
        host.stopped = str(e)
        host.disable(str(e))
    except KeyboardInterrupt:
        host.stopped = "interrupted"
        host.disable("interrupted")
        summary = host.summary()
        log.write({"type": "summary", **summary})
        log.close()
        host.link.close()
        raise
    finally:
        if opts.status:
            sys.stderr.write("\n")
    summary = host.summary()
    log.write({"type": "summary", **summary})
    log.close()
    host.link.close()
    return summary, error


# --------------------------------------------------------------------------- reference
