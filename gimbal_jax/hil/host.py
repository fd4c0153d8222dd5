"""Host side of the hardware loop (no JAX): the exported solver drives a gimbal over serial.

:func:`run_hil` opens a port (anything ``serial.serial_for_url`` opens: a device
path, ``socket://host:port``, a pseudo-terminal), homes the gimbal to the start
of the trajectory, then tracks it for ``duration_s`` of device time:

* every cycle it reads and logs the telemetry (1 kHz from the device);
* every 1/ik_rate s of device time it solves the IK of the trajectory's target at
  that time (and 2 ms later, for the rate feed-forward), clamps the command to the
  joint limits (less ``limit_margin``) and to ``max_slew``, and sends SET_POINT;
* with ``onboard_ik`` it sends the target instead (SET_TARGET: the trajectory's point at
  that time and its velocity) and the device solves the IK itself (docs/protocol.md,
  "On-board IK"); homing still sends SET_POINTs of the host's own solve;
* a HEARTBEAT at least every 20 ms;
* every session opens with the HELLO/INFO handshake, a confirmed DISABLE, a fresh
  telemetry frame, and a confirmed ENABLE (:mod:`gimbal_jax.hil.session`); the
  device's state is checked on every telemetry frame;
* every way out — the end, a fault, a lost link, Ctrl-C, any exception — ends with
  a DISABLE retried until acknowledged; "motors disabled" is logged only then, else
  ``disable_unconfirmed`` and the run's error says "DISABLE not confirmed"; with the
  link gone at that point (after an ENABLE), the host first reconnects within
  ``reconnect_timeout_s`` of the loss, handshakes, never ENABLEs, and DISABLEs
  (:meth:`_Host.shutdown`);
* a lost link (port error, or no telemetry for ``telemetry_timeout_s``) is logged,
  and the port reopened every 0.1 s; if it does not come back within
  ``reconnect_timeout_s``, :class:`LinkError` is raised (after the log and the
  summary are written);
* a device reset (a new boot id, in telemetry or in INFO after a reconnect): the host
  confirms DISABLE, logs ``device_reset``, and by ``on_reset`` either stops
  (``"stop"``, the default: exit status 2) or re-homes (``"rehome"``, at most
  ``max_resets`` times) to the trajectory's pose at the trajectory time where the
  reset interrupted it, and resumes from there: the trajectory clock pauses through
  the reset, it is never replayed and never skipped.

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
from . import timing as T
from ..names import SCENARIOS, TRAJECTORIES
from .counters import RunCounters, status_text, summarise
from .link import LinkError, LinkFault, SerialLink
from .log import LOG_FORMAT, LOG_VERSION, UNITS, JsonLog, rounded as _r
from .planner import Planner, minimum_jerk
from .session import DeviceFault, DeviceReset, Session

__all__ = ["DeviceFault", "DeviceReset", "DisableNotConfirmed", "HilOptions", "LinkError",
           "LinkFault", "run_hil"]

ON_RESET = ("stop", "rehome")


class DisableNotConfirmed(GimbalJaxError):
    """The run ended (for the reason in the message) and its DISABLE was never
    acknowledged: the motors may still be energised (until the device's watchdog)."""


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
    heartbeat_s: float = T.HEARTBEAT_S
    telemetry_timeout_s: float = T.TELEMETRY_TIMEOUT_S
    reconnect_timeout_s: float = 5.0
    home_timeout_s: float = 20.0
    home_slew_rad_s: float = 0.5
    settle_s: float = 0.2
    home_tolerance_deg: float = 0.5
    recover_s: float = T.RECOVER_S
    on_reset: str = "stop"
    max_resets: int = 1
    status: bool = False
    #: the controller's gains to send with SET_GAINS at every session start (name →
    #: per-joint list, the whole set of ``controller``'s kind); None: the device's own
    gains: dict | None = None
    controller: str = "cascaded_pi"
    #: the trajectory's start phase (s): the target at its time t + phase_s
    phase_s: float = 0.0
    #: the disturbance the device plays on the structure (``gimbal-jax virtual-device
    #: --scenario``, or impulses applied by hand to a real rig), as the operator declares
    #: it: recorded in the log for the report, never sent, not checked over the link
    scenario: str = "none"
    #: the seed S2's draws use on the device (virtual-device --seed)
    scenario_seed: int = 0
    #: send SET_TARGET (the device solves on board) instead of SET_POINT while tracking;
    #: the device must advertise it in INFO
    onboard_ik: bool = False



class _Host:
    """The tracking side of a run: homing, the trajectory, recoveries, the reset rule.
    The session (:class:`Session`) owns the link and the safety rules."""

    def __init__(self, opts: HilOptions, solver, decoding: EncoderDecoding, log: JsonLog,
                 link=None):
        self.o = opts
        self.solver = solver
        self.log = log
        self.n = RunCounters()       # what the summary reports
        self.s = Session(link or SerialLink(opts), log, self.n, solver.chain["limits"].shape[0],
                         solver.chain["limits"], decoding, opts)
        self.s.on_telemetry = self._on_telemetry
        traj = TRAJECTORIES.index(opts.trajectory)
        self.planner = Planner(solver, traj, opts.ik_rate_hz, opts.max_slew_rad_s,
                               opts.limit_margin_rad, phase_s=opts.phase_s)
        self.traj = traj
        self.t0_dev = None        # device time at trajectory t = 0
        self.t_traj = 0.0         # the last trajectory time tracked
        self.next_ik = 0.0
        self.recover_until = -math.inf
        self.stopped = "completed"
        self.last_status = 0.0
        self.lost_at = None       # host s the link was lost (None: up)

    @property
    def link(self):
        return self.s.link

    def now(self):
        return self.s.now()

    # ---------------------------------------------------------------- telemetry
    def _on_telemetry(self, rec, m):
        """Trajectory fields of a fresh telemetry record, and the statistics."""
        if self.t0_dev is None:
            return
        t = round(self.s.t_dev - self.t0_dev, 6)  # as logged, so the report selects the same
        # the closed-form pointing error (runtime/kinematics.py FastChain, tested equal to
        # pointing_error; ~1 µs where the matrix FK costs ~120 µs, every frame at 4 kHz)
        err = math.degrees(self.solver.fc.error(self.s.q_meas.tolist(),
                                                self.planner.target(t).tolist()))
        rec["t_traj"] = t
        rec["err_deg"] = round(err, 6)
        if self.s.t_dev < self.recover_until or not m["flags"] & pr.FLAG_ENABLED \
                or m["flags"] & pr.FLAG_HOLD:
            rec["recovering"] = True
            self.n.recovering += 1
        elif 0.0 <= t <= self.o.duration_s:
            self.n.errors.append(err)
            self.n.err_t.append(t)
        self.n.track_tel += 1

    # ---------------------------------------------------------------- sending
    def setpoint(self, t_traj):
        if self.o.onboard_ik:
            return self._send_target(t_traj)
        c0 = time.perf_counter()
        q, ff = self.planner.plan(t_traj, self.s.q_meas)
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
            self.s.event("blocked_out_of_limit", q=_r(sent["q"]), qd=_r(sent["qd"]))
            return False
        if c0 is not None:
            compute = (time.perf_counter() - c0) * 1e3
            self.n.compute_ms.append(compute)
            extra["compute_ms"] = round(compute, 4)
        self.s.remember_setpoint(seq, self.s.t_dev)
        self.s.send("set_point", data, seq=seq, q=_r(q), qd=_r(ff), **extra)
        self.n.setpoints += 1
        return True

    def _send_target(self, t_traj):
        """SET_TARGET: the trajectory's point (m, base frame) at ``t_traj`` and its
        velocity (m/s, the difference over FF_STEP_S); the device solves and echoes it."""
        p = self.planner.target(t_traj)
        v = (self.planner.target(t_traj + T.FF_STEP_S) - p) / T.FF_STEP_S
        t_us = int(round((self.t0_dev + t_traj) * 1e6))
        seq = self.link.next_seq()
        data = pr.set_target(seq, t_us, p, v)
        self.s.remember_setpoint(seq, self.s.t_dev)
        self.s.send("set_target", data, seq=seq, target=_r(p), rate=_r(v),
                    t_traj=round(t_traj, 6))
        self.n.targets += 1
        self.n.track_sp += 1

    # ---------------------------------------------------------------- session start
    def start(self, recovering: bool):
        """After a handshake: DISABLE confirmed, a fresh frame, the host's own watchdog
        fault cleared (any other latched fault stops the run), ENABLE confirmed."""
        if not self.s.command(pr.DISABLE):
            raise DeviceFault("DISABLE not confirmed at the start of the session")
        self.s.event("motors_disabled", reason="session start")
        self._wait_fresh()
        fault = self.s.last["fault"]
        if fault == pr.FAULT_HOST_SILENT:
            # the device disabled itself because this host went quiet (a lost link):
            # the cause is known and gone, so the host clears it; other faults stop
            if not self.s.command(pr.CLEAR_FAULT):
                raise DeviceFault("CLEAR_FAULT not confirmed")
            self.s.event("fault_cleared", code=fault, name=pr.FAULT_NAMES[fault])
        elif fault:
            raise DeviceFault(f"device fault latched: {pr.FAULT_NAMES.get(fault, fault)} "
                              f"(not cleared by the host)")
        if self.o.gains is not None:
            self.send_gains()
        if self.o.onboard_ik and self.s.info is not None and \
                not self.s.info["supported"] >> pr.SET_TARGET & 1:
            raise DeviceFault("--onboard-ik: the device does not solve on board (INFO does "
                              "not advertise SET_TARGET, supported bit 9); run without it, "
                              "or build the firmware with the exported solver")
        self.planner.restart(self.s.q_meas)
        if not self.s.command(pr.ENABLE):
            raise DeviceFault("ENABLE not confirmed")
        self.recover_until = (self.s.t_dev + self.o.recover_s) if recovering else -math.inf

    def send_gains(self):
        """SET_GAINS in parts, every part acknowledged (the set resent every
        COMMAND_RETRY_S until it is, for at most COMMAND_DEADLINE_S); a NACK or a device
        that does not run the controller is a :class:`DeviceFault`."""
        cid = {"cascaded_pi": pr.CONTROLLER_CASCADED_PI,
               "stabilised": pr.CONTROLLER_STABILISED}[self.o.controller]
        if self.s.info is not None and not self.s.info["controllers"] >> cid & 1:
            raise DeviceFault(f"the device does not run the {self.o.controller} controller "
                              f"(INFO controllers 0x{self.s.info['controllers']:02x}); the "
                              f"config's gains cannot be sent")
        t_end = self.now() + T.COMMAND_DEADLINE_S
        while self.now() < t_end:
            seq0 = self.link.seq
            parts = pr.set_gains_parts(seq0, self.o.gains, cid)
            for _ in parts:
                self.link.next_seq()
            for k, data in enumerate(parts):
                self.s.send("set_gains", data, seq=(seq0 + k) & 0xFFFF, part=k,
                            parts=len(parts))
            want = {(pr.SET_GAINS, (seq0 + k) & 0xFFFF) for k in range(len(parts))}
            t_retry = min(self.now() + T.COMMAND_RETRY_S, t_end)
            while self.now() < t_retry:
                self.s.poll()
                for key in list(want):
                    r = self.s.replies.pop(key, None)
                    if r == "ack":
                        want.discard(key)
                    elif r is not None:
                        raise DeviceFault(f"SET_GAINS refused by the device: "
                                          f"{pr.NACK_NAMES.get(r, f'reason {r}')}")
                if not want:
                    self.s.event("gains_set", controller=self.o.controller, parts=len(parts),
                                 gains={k: [float(x) for x in v]
                                        for k, v in self.o.gains.items()})
                    return
            self.n.command_retries += 1
        self.n.unconfirmed += 1
        raise DeviceFault(f"SET_GAINS not acknowledged within {T.COMMAND_DEADLINE_S:g} s")

    def _wait_fresh(self):
        """Until a fresh telemetry frame shows the last confirmed command applied."""
        t_end = self.now() + max(self.o.telemetry_timeout_s, 1.0)
        while self.now() < t_end:
            self.s.poll()
            if self.s.last is not None and self.s.last["cmd_seq"] == self.s.expect_seq:
                return
        raise LinkError(f"no telemetry from {self.o.port!r} within "
                        f"{max(self.o.telemetry_timeout_s, 1.0):g} s after the handshake")

    # ---------------------------------------------------------------- loop
    def cycle(self):
        """One pass: read (heartbeat when due), the link's liveness, a HOLD to recover."""
        self.s.poll()
        if self.s.last_tel is not None and \
                self.now() - self.s.last_tel > self.o.telemetry_timeout_s:
            if self.s.clock.stale_since is not None:   # frames come, but only old ones
                raise LinkFault("telemetry_stale",
                                f"no fresh telemetry for {self.o.telemetry_timeout_s:g} s, "
                                f"only stale frames ({self.n.stale} so far)")
            raise LinkError(f"device on {self.o.port!r} stopped answering (no fresh telemetry "
                            f"for {self.o.telemetry_timeout_s:g} s)")
        if self.s.need_recover:
            self._recover_hold()
        self.status_line()

    def _recover_hold(self):
        """A HOLD the host did not ask for (its heartbeats were lost): reported by the
        session; the host is alive, so it re-enables and slews back."""
        if not self.s.command(pr.ENABLE):
            raise DeviceFault("the device holds (watchdog) and ENABLE was not confirmed")
        self.planner.restart(self.s.q_meas)
        self.recover_until = self.s.t_dev + self.o.recover_s
        self.s.event("hold_recovered", t_dev=round(self.s.t_dev, 6))

    def home(self, t_start: float = 0.0):
        """Move to the trajectory's pose at ``t_start`` on a minimum-jerk profile (peak
        rate ``home_slew_rad_s``, with its rate feed-forward: steps and abrupt stops
        excite the drive's backlash), settle for ``settle_s``; the trajectory clock
        starts there, at ``t_start``."""
        s = self.s
        goal = np.clip(self.planner.ik(t_start, s.q_meas), self.planner.lo, self.planner.hi)
        start = s.q_meas.copy()
        t_begin = s.t_dev
        span = max(float(np.max(np.abs(goal - start))), 1e-6)
        T_ = max(1.875 * span / min(self.o.home_slew_rad_s, self.planner.max_slew), 0.05)
        # the timeout runs on both clocks: a device slower than real time (a plant twin
        # on a simulated clock) gets home_timeout_s of its own time
        t_end = self.now() + self.o.home_timeout_s
        t_end_dev = s.t_dev + self.o.home_timeout_s
        next_sp = s.t_dev
        tol = math.radians(self.o.home_tolerance_deg)
        arrived = None
        while True:
            self.cycle()
            if s.t_dev >= next_sp:
                s_ = min(max((s.t_dev - t_begin) / T_, 0.0), 1.0)
                q, ff = minimum_jerk(start, goal, T_, s_)
                q = np.clip(q, self.planner.lo, self.planner.hi)
                self._send_setpoint(q, ff, int(round(s.t_dev * 1e6)), phase="home")
                next_sp = s.t_dev + self.planner.period
                if s_ >= 1.0 and arrived is None and np.all(np.abs(s.q_meas - goal) < tol):
                    arrived = s.t_dev
            if arrived is not None and s.t_dev - arrived >= self.o.settle_s:
                break
            if self.now() > t_end and s.t_dev > t_end_dev:
                raise DeviceFault(
                    f"the gimbal did not reach the start pose within "
                    f"{self.o.home_timeout_s:g} s (error "
                    f"{np.degrees(np.max(np.abs(s.q_meas - goal))):.2f} deg)")
        self.planner.q_ik = goal
        self.planner.q_cmd = goal.copy()
        # the trajectory clock starts one setpoint lead from now, so that its first
        # setpoint, planned now, is applied about when it is due (track)
        self.t0_dev = s.t_dev - t_start + s.setpoint_lead(0.5 * self.planner.period)
        self.next_ik = t_start
        if self.n.track_wall[0] is None:
            self.n.track_wall[0] = time.perf_counter()
        s.event("tracking_start", t_dev=s.t_dev, t_traj=t_start)

    def track(self):
        """Setpoints on the IK grid t_k = k / ik_rate (trajectory time), each planned
        ``lead`` s before it is due: the measured median latency from the telemetry a
        setpoint is planned on to the device period that applies it (Session.setpoint_lead,
        at most half an IK period), so that it is applied about at t_k and followed for one
        IK period, as in the simulator, not for one period plus the link's latency."""
        period = self.planner.period
        while True:              # (a setpoint first: the one for t = 0 leaves at once)
            t = self.s.t_dev - self.t0_dev
            if t > self.o.duration_s:
                break
            lead = self.s.setpoint_lead(0.5 * period)
            if t + lead + 1e-9 >= self.next_ik:
                k = math.floor((t + lead) / period + 1e-9)
                self.t_traj = k * period
                self.setpoint(self.t_traj)
                self.next_ik = (k + 1) * period
            self.cycle()
        self.n.track_wall[1] = time.perf_counter()

    def run(self):
        """Connect, home, track; a lost link reconnects, a reset follows ``on_reset``."""
        self.s.connect()
        self.start(recovering=False)
        while True:
            try:
                if self.t0_dev is None:
                    self.home(0.0)
                self.track()
                return
            except LinkError as e:
                try:
                    self.reconnect(str(e))
                except DeviceReset as r:
                    self.on_reset(r)
            except DeviceReset as r:
                self.on_reset(r)

    def reconnect(self, why: str):
        self.lost_at = self.now()
        self.s.event("link_lost", detail=why)
        self.best_effort_disable(f"link lost: {why}")
        self.link.close()
        t_end = self.now() + self.o.reconnect_timeout_s
        last = why
        while self.now() < t_end:
            self.link.sleep(0.1)
            try:
                self.s.connect()
                self.start(recovering=True)
            except LinkError as e:
                last = str(e)
                self.link.close()
                continue
            self.n.reconnects += 1
            self.lost_at = None
            self.s.event("reconnected", t_dev=self.s.t_dev)
            return
        raise LinkError(f"link lost ({why}); the link did not come back within "
                        f"{self.o.reconnect_timeout_s:g} s (last: {last})")

    def best_effort_disable(self, why):
        """One DISABLE on a link that is going (not confirmed: nothing can be)."""
        try:
            if self.link.ser is not None:
                self.s.simple(pr.DISABLE)
        except GimbalJaxError:
            pass
        self.s.event("disable_unconfirmed", reason=why)

    def on_reset(self, r: DeviceReset):
        """The rule for a device reset (module docstring): DISABLE confirmed, logged,
        then stop or re-home without replaying the trajectory clock."""
        self.n.resets += 1
        self.s.event("device_reset", old_boot_id=r.old, new_boot_id=r.new,
                     t_traj=round(self.t_traj, 6), rule=self.o.on_reset)
        if self.o.on_reset != "rehome" or self.n.resets > self.o.max_resets:
            raise DeviceFault(f"{r}; run stopped (on_reset={self.o.on_reset}, "
                              f"{self.n.resets} reset(s), at most {self.o.max_resets} "
                              f"re-homed)" if self.o.on_reset == "rehome" else
                              f"{r}; run stopped (on_reset=stop)")
        if self.s.info is None or self.s.info["boot_id"] != r.new:
            self.s.handshake()             # the reset came in telemetry: INFO again
        self.start(recovering=False)
        resume = self.t_traj if self.t0_dev is not None else 0.0
        self.t0_dev = None
        self.s.event("rehome", t_traj=round(resume, 6))
        self.home(resume)
        self.recover_until = self.s.t_dev + self.o.recover_s

    def shutdown(self, why) -> bool:
        """DISABLE until acknowledged, whatever ended the run; True when confirmed.
        Nothing the device says may stop this (the session is made lenient).

        The rule when the link is gone (a port error, or not one frame from the device
        through the whole DISABLE deadline) and this host ever sent ENABLE: reconnect
        (the port reopened every 0.1 s until ``reconnect_timeout_s`` after the loss),
        HELLO/INFO (a new boot id is adopted, logged, never re-enabled), DISABLE until
        acknowledged, then stop.  Only if that fails: ``disable_unconfirmed``."""
        self.s.strict = False
        ok, gone = self._disable_once()
        if not ok and gone and self.s.enable_sent and self.s.info is not None:
            ok = self._disable_after_reconnect(why)
        self.n.disable_confirmed = ok
        self.s.event("motors_disabled" if ok else "disable_unconfirmed", reason=why)
        return ok

    def _disable_once(self):
        """DISABLE on the link as it is: (confirmed, link gone)."""
        try:
            if self.link.ser is None and self.s.info is not None:
                self.link.open()           # the port may be back: DISABLE must get through
        except GimbalJaxError:
            return False, True
        frames0 = self.s.frames_in
        try:
            ok = self.link.ser is not None and self.s.command(pr.DISABLE)
        except LinkError:
            return False, True
        except (GimbalJaxError, OSError, ValueError):
            return False, False
        return ok, self.link.ser is None or self.s.frames_in == frames0

    def _disable_after_reconnect(self, why) -> bool:
        if self.lost_at is None:
            self.lost_at = self.now()
            self.s.event("link_lost", detail=f"while disabling ({why})")
        t_end = self.lost_at + self.o.reconnect_timeout_s
        while self.now() < t_end:
            self.link.close()
            self.link.sleep(0.1)
            try:
                try:
                    self.s.connect()
                except DeviceReset as r:        # INFO adopted: disable that boot
                    self.n.resets += 1
                    self.s.event("device_reset", old_boot_id=r.old, new_boot_id=r.new,
                                 rule="disable only")
                self.n.reconnects += 1
                self.s.event("reconnected", t_dev=self.s.t_dev, purpose="disable")
                if self.s.command(pr.DISABLE):
                    return True
            except LinkFault:
                return False                     # another device / protocol: hands off
            except (LinkError, OSError, ValueError):
                continue
        return False

    def status_line(self):
        if not self.o.status:
            return
        now = time.perf_counter()
        if now - self.last_status < 0.25:
            return
        self.last_status = now
        sys.stderr.write(status_text(self.n, self.now(), self.s.t_dev,
                                     self.link.counters()["crc_errors"]))
        sys.stderr.flush()

    def summary(self) -> dict:
        info = self.s.info
        device = None if info is None else {
            "firmware_id": info["firmware_id"], "boot_id": self.s.boot_id,
            "protocol_version": info["version"], "joints": info["n"],
            "control_rate_hz": info["control_rate_hz"]}
        return summarise(self.n, self.o, self.stopped, self.link.counters(), self.s.seqs,
                         self.s.t_dev, self.t0_dev, device)


def run_hil(opts: HilOptions, solver, decoding: EncoderDecoding,
            header_extra: dict | None = None, link=None):
    """Run the loop; returns ``(summary, error)`` where error is None or the
    :class:`GimbalJaxError` that ended it (a :class:`DisableNotConfirmed` when the
    final DISABLE was never acknowledged).  Every way out — the end, any exception,
    Ctrl-C — first sends DISABLE until acknowledged, then writes the summary and
    closes the log; Ctrl-C and exceptions that are not the package's errors (a bug)
    are re-raised after that.  ``link``: another link than the serial port (the
    in-process loopback)."""
    if opts.trajectory not in TRAJECTORIES:
        raise ValueError(f"unknown trajectory {opts.trajectory!r}")
    if opts.scenario not in SCENARIOS or opts.scenario == "base":
        raise ValueError(f"scenario {opts.scenario!r}: expected one of none, S1, S2, S3")
    if not math.isfinite(opts.phase_s):
        raise ValueError(f"phase_s {opts.phase_s!r}: expected a finite number of seconds")
    if opts.on_reset not in ON_RESET:
        raise ValueError(f"on_reset {opts.on_reset!r}: expected one of {ON_RESET}")
    log = JsonLog(opts.log_path)
    log.write({"type": "header", "format": LOG_FORMAT, "version": LOG_VERSION,
               "options": asdict(opts), "joint_limits_rad": solver.chain["limits"].tolist(),
               "encoder": decoding.as_record(), "units": UNITS,
               "protocol_version": pr.PROTOCOL_VERSION, "timing": T.CONSTANTS,
               **(header_extra or {})})
    host = _Host(opts, solver, decoding, log, link)
    error = reraise = None
    try:
        host.run()
        why = "finished"
    except GimbalJaxError as e:
        error, why = e, str(e)
        host.stopped = str(e)
    except KeyboardInterrupt as e:
        reraise, why = e, "interrupted"
        host.stopped = "interrupted"
    except BaseException as e:     # a bug, a NaN, a shape: still DISABLE, summary, log
        reraise, why = e, f"internal error: {type(e).__name__}: {e}"
        host.stopped = why
        host.s.event("internal_error", detail=why)
    finally:
        if opts.status:
            sys.stderr.write("\n")
    confirmed = host.shutdown(why)
    if not confirmed and host.s.enable_sent:
        error = DisableNotConfirmed(f"{error or host.stopped}; DISABLE not confirmed (no "
                                    f"acknowledgement within {T.COMMAND_DEADLINE_S:g} s)")
        if reraise is None:
            host.stopped = str(error)
    summary = host.summary()
    summary["controller"] = {"kind": opts.controller, "gains_sent": opts.gains is not None}
    if header_extra and "effective_config" in header_extra:
        summary["effective_config"] = header_extra["effective_config"]
    log.write({"type": "summary", **summary})
    log.close()
    host.link.close()
    if reraise is not None:
        raise reraise
    return summary, error
