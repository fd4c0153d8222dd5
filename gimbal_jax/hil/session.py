"""One session with the device (no JAX): handshake, frames in, commands out, and the
safety rules that follow the device's state, not its one-off messages.

* :meth:`Session.connect` opens the port and sends HELLO until INFO answers (everything
  read before INFO was queued earlier and is dropped, counted); INFO's version, joint
  count, encoder decoding and limits must match the host's, else one
  :class:`~gimbal_jax.hil.link.LinkFault` naming both sides.
* Every telemetry frame is checked: boot id (a new one raises :class:`DeviceReset`),
  joint count, finite fields (else :class:`DeviceFault`), sequence (duplicates and
  replays counted and dropped — a TELEMETRY frame of the current boot id is judged on
  its boot id and sequence before the rest of it is decoded), clock and age (:mod:`supervisor`), and the state it
  reports against the state the host asked for: a latched fault is a
  :class:`DeviceFault` whether or not its FAULT frame arrived, a HOLD the host did
  not ask for is reported and recovered (``need_recover``), a device that dropped out
  of ENABLED by itself is a fault.
* :meth:`Session.command` sends ENABLE / DISABLE / CLEAR_FAULT until acknowledged (an
  ACK, or telemetry echoing its sequence in the asked-for state) or the deadline.
* The DISABLE that ends a run, with the link gone (a port error, or no frame in the
  deadline: ``frames_in`` did not move): the host (``host._Host.shutdown``) reconnects
  within its reconnect timeout of the loss, handshakes (:meth:`Session.connect`; a new
  boot id adopted, no ENABLE), and sends DISABLE until acknowledged; only if that fails
  is it "DISABLE not confirmed".
"""
from __future__ import annotations

import math
import statistics
from collections import deque

import numpy as np

from .. import GimbalJaxError
from . import protocol as pr
from . import timing as T
from .link import LinkError, LinkFault
from .log import rounded as _r
from .supervisor import ClockCheck, RoundTrips

__all__ = ["DeviceFault", "DeviceReset", "Session"]


class DeviceFault(GimbalJaxError):
    """The device reported a fault the loop cannot continue through."""


class DeviceReset(GimbalJaxError):
    """The device's boot id changed: it reset (motors off, clock restarted)."""

    def __init__(self, old: int, new: int):
        super().__init__(f"device reset (boot id {old:08x} -> {new:08x})")
        self.old, self.new = old, new


#: setpoints whose apply latency the lead is the median of (Session.setpoint_lead)
SETPOINT_LEAD_WINDOW = 25

_WANT = {pr.ENABLE: lambda m: m["flags"] & pr.FLAG_ENABLED and not m["flags"] & pr.FLAG_HOLD,
         pr.DISABLE: lambda m: not m["flags"] & pr.FLAG_ENABLED,
         pr.CLEAR_FAULT: lambda m: m["fault"] == 0}


class Session:
    """The link plus what the host knows of the device: ``info`` (INFO's fields),
    ``boot_id``, ``t_dev`` (s, device clock, unwrapped), ``q_meas`` (rad),
    ``last_tel`` (host s of the last fresh telemetry), ``expect`` ("off" or
    "enabled": what the host last had acknowledged)."""

    def __init__(self, link, log, counters, n_joints: int, limits, decoding, opts):
        self.link = link
        self.log = log
        self.n = counters
        self.n_joints = n_joints
        self.limits = np.asarray(limits, float)
        self.decoding = decoding
        self.o = opts
        self.seqs = pr.SeqTracker()
        self.clock = ClockCheck()
        self.rtts = RoundTrips()
        self.info = None
        self.boot_id = None
        self.t_dev = None
        self.q_meas = None
        self.last_tel = None
        self.flags = 0
        self.expect = "off"
        self.expect_seq = None
        self.need_recover = False
        self.open_faults = set()
        self.sent_at = {}          # setpoint seq -> host time
        self.decided_at = {}       # setpoint seq -> device time (s) of the data it used
        #: device s from the telemetry a setpoint was planned on to the period that applied
        #: it (its echo), the last SETPOINT_LEAD_WINDOW setpoints (setpoint_lead)
        self.apply_latency = deque(maxlen=SETPOINT_LEAD_WINDOW)
        self.last_echo = None
        self.replies = {}          # (msg id, seq) -> "ack" or NACK reason
        self.echo = {}             # telemetry that echoed a command's seq: cmd seq -> msg
        self.last_hb = -math.inf
        self.last_hb_dev = -math.inf
        self.pending = []
        self.last = None           # the last fresh telemetry message
        self.fresh_frames = 0      # fresh telemetry frames so far
        self.frames_in = 0         # frames of any kind read by poll()
        self.enable_sent = False
        #: False while shutting down: nothing the device says may stop the DISABLE
        #: (a reset is adopted, clock faults and NaN fields only logged)
        self.strict = True
        self.on_telemetry = lambda rec, m: None
        self.t_start = link.now()

    def now(self) -> float:
        """Host s since the session object was made."""
        return self.link.now() - self.t_start

    def event(self, kind, **fields):
        self.log.write({"type": "event", "kind": kind, **fields,
                        "t_host": round(self.now(), 6)})

    # ---------------------------------------------------------------- sending
    def send(self, kind, data, **extra):
        self.link.send(data)
        self.log.write({"type": "command", "kind": kind, "t_host": round(self.now(), 6),
                        **extra})

    def simple(self, msg_id) -> int:
        seq = self.link.next_seq()
        self.send(pr.MESSAGE_NAMES[msg_id].lower(), pr.command(msg_id, seq), seq=seq)
        if msg_id == pr.HEARTBEAT:
            self.n.heartbeats += 1
            self.last_hb = self.now()
            self.last_hb_dev = self.t_dev if self.t_dev is not None else -math.inf
        return seq

    def heartbeat_if_due(self):
        """At least every HEARTBEAT_S of host time and of device time."""
        if self.now() - self.last_hb >= self.o.heartbeat_s or (
                self.t_dev is not None and self.t_dev - self.last_hb_dev >= self.o.heartbeat_s):
            self.simple(pr.HEARTBEAT)

    def command(self, msg_id, deadline_s: float = T.COMMAND_DEADLINE_S) -> bool:
        """Send ENABLE / DISABLE / CLEAR_FAULT every COMMAND_RETRY_S until confirmed,
        for at most ``deadline_s``; True when confirmed.  A NACK of ENABLE (fault
        latched) is a :class:`DeviceFault`."""
        name = pr.MESSAGE_NAMES[msg_id]
        t_end = self.now() + deadline_s
        seqs = []
        fresh0 = self.fresh_frames
        while self.now() < t_end:
            if seqs:
                self.n.command_retries += 1
            seqs.append(self.simple(msg_id))
            self.enable_sent |= msg_id == pr.ENABLE
            t_retry = min(self.now() + T.COMMAND_RETRY_S, t_end)
            while self.now() < t_retry:
                self.poll()
                for s in seqs:
                    r = self.replies.pop((msg_id, s), None)
                    if r == "ack" or (s in self.echo and _WANT[msg_id](self.echo[s])):
                        self._confirmed(msg_id, s)
                        return True
                # motors off is also proven by a fresh frame read since the DISABLE was
                # sent that shows them off (a device that disabled itself, deaf or not)
                if msg_id == pr.DISABLE and self.fresh_frames > fresh0 and \
                        not self.last["flags"] & pr.FLAG_ENABLED:
                    self._confirmed(msg_id, seqs[-1])
                    self.event("disable_confirmed_by_state", flags=self.last["flags"])
                    return True
                    if r is not None:
                        reason = pr.NACK_NAMES.get(r, f"reason {r}")
                        raise DeviceFault(f"{name} refused by the device: {reason}"
                                          + self._fault_text())
        self.n.unconfirmed += 1
        self.event("command_unconfirmed", command=name.lower(), attempts=len(seqs),
                   deadline_s=deadline_s)
        return False

    def _confirmed(self, msg_id, seq):
        # a fault stays open (counted once, however often it is seen) until the command
        # that ends it is confirmed: ENABLE releases a hold, CLEAR_FAULT a latched fault
        self.echo.clear()
        if msg_id == pr.ENABLE:
            self.expect, self.expect_seq = "enabled", seq
            self.need_recover = False
            self.open_faults.discard(pr.FAULT_WATCHDOG)
        elif msg_id == pr.DISABLE:
            self.expect, self.expect_seq = "off", seq
        elif msg_id == pr.CLEAR_FAULT:
            self.open_faults.clear()

    def _fault_text(self):
        names = [pr.FAULT_NAMES.get(c, f"code {c}") for c in sorted(self.open_faults)]
        return f" ({', '.join(names)})" if names else ""

    # ---------------------------------------------------------------- handshake
    def connect(self):
        """Open the port and run HELLO → INFO (see the module docstring)."""
        self.link.open()
        return self.handshake()

    def handshake(self):
        """HELLO until INFO, on the open port."""
        self.seqs.reset()
        self.pending = []
        self.last_tel = None
        self.last = None
        self.expect, self.expect_seq = "off", None
        t_end = self.now() + T.HANDSHAKE_S
        next_hello = self.now()
        while self.now() < t_end:
            if self.now() >= next_hello:
                seq = self.link.next_seq()
                self.send("hello", pr.hello(seq), seq=seq)
                next_hello = self.now() + T.HELLO_RETRY_S
            frames = self.link.read()
            for i, f in enumerate(frames):
                if f.msg_id != pr.INFO:
                    self.n.pre_handshake += 1
                    continue
                try:
                    info = pr.decode_payload(f)
                except pr.ProtocolError as e:
                    raise LinkFault("protocol_mismatch", f"device's INFO unreadable: {e}") \
                        from None
                self._check_info(info)
                self.seqs.update(f.seq)
                self.pending = frames[i + 1:]
                self._adopt(info)
                return info
        foreign = self.link.foreign()
        bad = self.link.counters()["bad_headers"]
        if foreign is not None:
            raise LinkFault("protocol_mismatch",
                            f"device on {self.o.port!r} speaks protocol version {foreign}, "
                            f"this host speaks {pr.PROTOCOL_VERSION} ({bad} bad headers)")
        raise LinkError(f"no INFO answer to HELLO from {self.o.port!r} within "
                        f"{T.HANDSHAKE_S:g} s (is a gimbal on that port?)")

    def _check_info(self, m):
        side = lambda what, dev, host: LinkFault(
            "protocol_mismatch", f"device {what} {dev}, the host's {host}")
        if m["version"] != pr.PROTOCOL_VERSION:
            raise side("protocol version", m["version"], pr.PROTOCOL_VERSION)
        if m["n"] != self.n_joints:
            raise side("has joints:", m["n"], f"config has {self.n_joints}")
        f4 = lambda a: np.asarray(a, np.float32).astype(float)
        if not (np.allclose(m["counts_per_rev"], f4(self.decoding.counts_per_rev), rtol=1e-6)
                and np.allclose(m["reduction"], f4(self.decoding.reduction), rtol=1e-6)):
            raise side("encoder counts/rev × reduction",
                       f"{_r(m['counts_per_rev'])} × {_r(m['reduction'])}",
                       f"config {_r(self.decoding.counts_per_rev)} × "
                       f"{_r(self.decoding.reduction)}")
        lim = np.stack([m["limit_lo"], m["limit_hi"]], axis=1)
        if not np.allclose(lim, f4(self.limits), atol=1e-6):
            raise side("joint limits (rad)", _r(lim.ravel(), 5),
                       f"config {_r(self.limits.ravel(), 5)}")

    def _adopt(self, info):
        old = self.boot_id
        self.info = info
        self.boot_id = info["boot_id"]
        self.clock = ClockCheck(info["clock_scale"])
        self.clock.reset(info["t_us"], self.now())
        self.t_dev = self.clock.t_dev
        self.log.write({"type": "event", "kind": "info", "t_host": round(self.now(), 6),
                        **{k: (v.tolist() if isinstance(v, np.ndarray) else v)
                           for k, v in info.items()}})
        if old is not None and old != self.boot_id:
            raise DeviceReset(old, self.boot_id)

    # ---------------------------------------------------------------- receiving
    def poll(self):
        """Read and handle what arrived; heartbeat when due."""
        frames, self.pending = self.pending + self.link.read(), []
        self.frames_in += len(frames)
        for i, f in enumerate(frames):
            try:
                self._frame(f)
            except DeviceReset:
                self.pending = frames[i + 1:]
                raise
        if self.link.ser is not None:
            self.heartbeat_if_due()

    def _frame(self, f):
        # fast path: a repeat or replay of the current boot's telemetry is counted and
        # dropped on its boot id and sequence alone (a 3x flood is mostly these)
        if f.msg_id == pr.TELEMETRY and self.boot_id is not None and \
                pr.telemetry_boot_id(f) == self.boot_id and self.seqs.is_old(f.seq):
            return
        try:
            msg = pr.decode_payload(f)
        except pr.ProtocolError as e:
            self.event("bad_payload", detail=str(e))
            return
        if f.msg_id == pr.TELEMETRY and msg["boot_id"] != self.boot_id:
            old = self.boot_id
            self.boot_id = msg["boot_id"]
            self.seqs.reset()
            self.clock.reset()
            self.expect, self.expect_seq = "off", None
            self.open_faults.clear()
            self.seqs.update(f.seq)
            if self.strict:
                raise DeviceReset(old, self.boot_id)
            self.event("device_reset", old_boot_id=old, new_boot_id=self.boot_id)
            return
        gap = self.seqs.update(f.seq)
        if gap < 0:
            return                                   # duplicate or replay: counted only
        if gap:
            self.event("sequence_gap", missing=gap, seq=self.seqs.unwrapped(f.seq))
        if f.msg_id == pr.TELEMETRY:
            self._telemetry(msg, self.seqs.unwrapped(f.seq), self.seqs.was_late)
        elif f.msg_id == pr.FAULT:
            self.n.fault_frames += 1
            self._note_fault(msg["code"], "fault frame")
        elif f.msg_id in (pr.ACK, pr.NACK):
            self.replies[(msg["msg_id"], msg["seq"])] = (
                "ack" if f.msg_id == pr.ACK else msg["reason"])
            if f.msg_id == pr.NACK:
                self.n.nacks += 1
            self.event(pr.MESSAGE_NAMES[f.msg_id].lower(),
                       **{k: int(v) for k, v in msg.items()})
        elif f.msg_id == pr.INFO:
            self._adopt(msg)

    def _note_fault(self, code, via):
        """Count a fault once per occurrence, however it was seen."""
        if code in self.open_faults:
            return
        self.open_faults.add(code)
        self.n.faults += 1
        name = pr.FAULT_NAMES.get(code, f"code {code}")
        self.n.fault_names[name] = self.n.fault_names.get(name, 0) + 1
        self.event("fault", code=code, name=name, via=via)

    def _telemetry(self, m, useq, late=False):
        if m["n"] != self.n_joints:
            raise LinkFault("protocol_mismatch", f"device sends telemetry for {m['n']} joints, "
                            f"the host's config has {self.n_joints}")
        t_read = self.now()
        self.n.telemetry_samples += 1
        self.echo[m["cmd_seq"]] = m      # state confirmation holds for a late frame too
        if late:
            # numbered before a frame already taken (a control frame overtook it, protocol.
            # SeqTracker): logged and counted, but neither the clock's nor the loop's newest
            self.log.write({"type": "telemetry", "t_host": round(t_read, 6), "seq": useq,
                            "t_dev_raw": round(m["t_us"] * 1e-6, 6), "late": True,
                            "flags": m["flags"], "fault": m["fault"],
                            "counts": [int(c) for c in m["counts"]]})
            return
        try:
            t_dev, age, stale = self.clock.update(m["t_us"], t_read)
        except LinkFault:
            if self.strict:
                raise
            t_dev, age, stale = m["t_us"] * 1e-6, math.inf, True
        q = self.decoding.angle(m["counts"])
        rec = {"type": "telemetry", "t_host": round(t_read, 6), "seq": useq,
               "t_dev": round(t_dev, 6), "flags": m["flags"], "fault": m["fault"],
               "sp_seq": m["sp_seq"], "cmd_seq": m["cmd_seq"],
               "counts": m["counts"].tolist(), "q": _r(q), "gyro": _r(m["gyro"], 5),
               "voltage": _r(m["voltage"], 4), "current": _r(m["current"], 5),
               "age_ms": round(age * 1e3, 3) if math.isfinite(age) else None}
        # (rounding keeps a non-finite value non-finite; the sum of finite float32 values
        # is finite: one test per frame, the names only when it fails)
        if not math.isfinite(sum(rec["gyro"]) + sum(rec["voltage"]) + sum(rec["current"])):
            bad = [k for k in ("gyro", "voltage", "current")
                   if not all(map(math.isfinite, rec[k]))]
            self.n.non_finite += 1
            self.log.write(rec)                      # logged (NaN as null), then stopped
            if not self.strict:
                return
            raise DeviceFault(f"device sent a non-finite telemetry field: {', '.join(bad)}")
        if stale:
            self.n.stale += 1
            rec["stale"] = True
            self.log.write(rec)                      # counted and logged, not used
            return
        self.t_dev, self.q_meas, self.flags, self.last_tel = t_dev, q, m["flags"], t_read
        self.last = m
        self.fresh_frames += 1
        self._echo_round_trip(m, rec, t_dev)
        if self.strict:
            self._check_state(m)
        self.on_telemetry(rec, m)
        self.log.write(rec)

    def _echo_round_trip(self, m, rec, t_dev):
        if m["sp_seq"] != self.last_echo:
            self.last_echo = m["sp_seq"]
            t_sent = self.sent_at.pop(m["sp_seq"], None)
            if t_sent is not None:
                rtt = self.now() - t_sent
                self.n.rtt_ms.append(rtt * 1e3)
                rec["rtt_ms"] = round(rtt * 1e3, 4)
                self.rtts.update(rtt)
            t_plan = self.decided_at.pop(m["sp_seq"], None)
            if t_plan is not None:
                self.apply_latency.append(t_dev - t_plan)

    def remember_setpoint(self, seq: int, t_plan: float):
        """A setpoint ``seq`` sent now, planned on telemetry of device time ``t_plan`` s."""
        for d, v in ((self.sent_at, self.link.now() - self.t_start), (self.decided_at, t_plan)):
            d[seq] = v
            if len(d) > 256:
                d.pop(next(iter(d)))

    def setpoint_lead(self, cap_s: float) -> float:
        """How far ahead of its time (s, device clock) a setpoint is planned so that it is
        applied about when it is due: the median apply latency of the last setpoints
        (telemetry → host → link → device), within [0, cap_s]; 0 until three are known."""
        if len(self.apply_latency) < 3:
            return 0.0
        # (statistics, not NumPy: np.median's first call costs ~17 ms of lazy set-up,
        # a stall the loop cannot afford at the start of tracking)
        return min(max(statistics.median(self.apply_latency), 0.0), cap_s)

    def _check_state(self, m):
        """The state the device reports against the state the host asked for (judged
        only once the device has applied the host's last command: cmd_seq echoes it)."""
        flags, fault = m["flags"], m["fault"]
        if fault:
            self._note_fault(fault, "telemetry")
        if flags & pr.FLAG_HOLD:
            self._note_fault(pr.FAULT_WATCHDOG, "telemetry")
        if self.expect != "enabled" or m["cmd_seq"] != self.expect_seq:
            return
        if fault:
            raise DeviceFault(f"device fault: {pr.FAULT_NAMES.get(fault, f'code {fault}')}")
        if flags & pr.FLAG_HOLD:
            if not self.need_recover:
                self.n.holds += 1
                self.event("unexpected_hold", t_dev=round(self.t_dev, 6))
            self.need_recover = True
        elif not flags & pr.FLAG_ENABLED:
            raise DeviceFault(f"device left ENABLED by itself (flags 0x{flags:02x})")
