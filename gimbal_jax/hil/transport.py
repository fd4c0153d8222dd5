"""The virtual device's transport (no JAX): what sits between :class:`Firmware` and a
port — sequence numbers, the send buffer, and fault injection (:class:`Faults`).

Used by the pty server (:mod:`gimbal_jax.hil.server`, wall clock) and the in-process
loopback link (:mod:`gimbal_jax.hil.loopback`, a simulated clock); ``now`` is that
clock's seconds, and every :class:`Faults` time is seconds since :meth:`start`.

Send buffer: two lanes.  Control frames (ACK, NACK, FAULT, INFO) always go out before
any telemetry; telemetry keeps at most ``TX_TELEMETRY_FRAMES`` frames and drops its
OLDEST first when a host does not read (counted in ``tx_overflow_frames``).
"""
from __future__ import annotations

import math
import random
from collections import deque
from dataclasses import dataclass, field

from . import protocol as pr
from . import timing as T

__all__ = ["DeviceStats", "DeviceTransport", "Faults"]


@dataclass
class Faults:
    """Fault injection; times are s since the device started serving.

    Link damage: corrupt_rate (probability per frame that one bit flips), drop_rate
    (probability per byte that it is lost), jitter_ms (each frame delayed by U(0, j)
    ms, order kept), disconnect_after_s / reconnect_after_s (the port vanishes, and
    comes back after that long; None: never).

    Device misbehaviour (each one of issue 25's findings):
    stuck_encoder_after_s — device s after which joint 0's counts freeze;
    reset_after_s — the firmware resets (new boot id, clock 0, motors off), the port
    kept; with reset_reenumerate the port also vanishes for reenumerate_s (a Teensy
    resetting re-enumerates its USB device);
    lose_faults / lose_acks — the first k FAULT / ACK frames are lost;
    deaf_after_s / deaf_for_s — the device hears nothing (heartbeats lost) then;
    freeze_clock_after_s — the time field of telemetry and INFO stops advancing;
    nan_after_s — the telemetry current field is NaN from then on;
    repeat_telemetry — every telemetry frame is sent that many times (same bytes);
    replay_after_s — one telemetry frame from replay_age_s earlier is sent again;
    delay_telemetry_after_s / delay_telemetry_s — telemetry held back that long;
    protocol_version — the version the device speaks (2: this one);
    truncate_after_s / silence_s — one frame cut after its header, then silence.

    test_mode — the firmware honours TEST_MODE requests (the conformance suite's; the
    modes play the misbehaviours above on request, docs/protocol.md "Test mode")."""

    corrupt_rate: float = 0.0
    drop_rate: float = 0.0
    jitter_ms: float = 0.0
    disconnect_after_s: float | None = None
    reconnect_after_s: float | None = None
    stuck_encoder_after_s: float | None = None
    seed: int = 0
    reset_after_s: float | None = None
    reset_reenumerate: bool = False
    reenumerate_s: float = 0.5
    lose_faults: int = 0
    lose_acks: int = 0
    deaf_after_s: float | None = None
    deaf_for_s: float = math.inf
    freeze_clock_after_s: float | None = None
    nan_after_s: float | None = None
    repeat_telemetry: int = 1
    replay_after_s: float | None = None
    replay_age_s: float = 2.0
    delay_telemetry_after_s: float | None = None
    delay_telemetry_s: float = 0.0
    protocol_version: int = pr.PROTOCOL_VERSION
    truncate_after_s: float | None = None
    silence_s: float = 0.0
    test_mode: bool = True


@dataclass
class DeviceStats:
    ticks: int = 0
    frames_sent: int = 0
    telemetry_sent: int = 0
    corrupted_frames: int = 0
    dropped_bytes: int = 0
    damaged_telemetry: int = 0
    tx_overflow_frames: int = 0
    shadowed_frames: int = 0
    lost_control_frames: int = 0
    rx_frames: int = 0
    rx_ignored_bytes: int = 0
    rx_crc_errors: int = 0
    rx_resyncs: int = 0
    rx_timeouts: int = 0
    overruns: int = 0
    disconnects: int = 0
    resets: int = 0
    wall_s: float = 0.0
    #: telemetry frames written with their bytes intact but a pause inside the frame longer
    #: than a receiver may wait (a starved device process, or a host too far behind in its
    #: reads for the server to wait out, hil/server.py): a host may drop them by its
    #: inter-byte timeout, so they are not counted intact
    stalled_telemetry: int = 0
    #: unwrapped sequence numbers of telemetry frames written intact (and, from the pty
    #: server, in time), as [first, last] runs
    intact_telemetry_runs: list = field(default_factory=list)

    def add_intact(self, seq: int):
        r = self.intact_telemetry_runs
        if r and r[-1][1] == seq - 1:
            r[-1][1] = seq
        else:
            r.append([seq, seq])


def _after(t, since):
    return since is not None and t >= since


class DeviceTransport:
    """Firmware ↔ bytes, with fault injection.  ``start(now)``, then ``receive(data,
    now)`` for what the host sent, ``tick(now)`` once per control period and
    ``take(now)`` for the bytes to write; ``port_up(now)`` says whether the port
    exists (unplugged, re-enumerating)."""

    def __init__(self, firmware, faults: Faults | None = None, speed: float = 1.0):
        self.fw = firmware
        self.f = faults or Faults()
        self.fw.version = self.f.protocol_version
        self.fw.decoder = pr.FrameDecoder(self.fw.version)
        self.fw.clock_scale = float(speed)
        self.rng = random.Random(self.f.seed)
        self.stats = DeviceStats()
        self.seq = 0
        self.unwrapped = -1
        self.control = deque()    # [release, bytes, None]
        self.telemetry = deque()  # [release, bytes, unwrapped seq if intact]
        self.delay_line = deque() # telemetry late on its way (delay_telemetry_*): unbounded
        self.t0 = None
        self._prev_tail = b""
        self._lost = {pr.FAULT: self.f.lose_faults, pr.ACK: self.f.lose_acks}
        self._frozen_us = None
        self._history = deque(maxlen=4096)   # (t, telemetry bytes) for a replay
        self._replayed = False
        self._reset_at = None
        self._truncated = False
        self._silent_until = -math.inf
        self._now = 0.0
        self._tests = {}            # TEST_MODE mode -> (device-transport s it ends, arg)
        self._reset_now = False
        self._rep = max(1, self.f.repeat_telemetry)
        if self.f.test_mode:
            self.fw.test_hook = self._test_mode

    def _test_mode(self, mode, duration_s, arg) -> bool:
        """Play a TEST_MODE request (its ACK is already queued when this runs)."""
        t, f = self._t(self._now), self.f
        end = t + duration_s if duration_s > 0 else math.inf
        if mode == pr.TEST_NONE:
            self._tests.clear()
        elif mode in (pr.TEST_RESET, pr.TEST_RESET_REENUMERATE):
            self._reset_now = True
            f.reset_reenumerate = mode == pr.TEST_RESET_REENUMERATE
            f.reenumerate_s = duration_s or 0.5
        elif mode in (pr.TEST_FREEZE_CLOCK, pr.TEST_NAN_TELEMETRY):
            self._tests[mode] = (end, arg)
        elif mode == pr.TEST_REPEAT_TELEMETRY and 1 <= arg <= 100:
            self._tests[mode] = (end, arg)
        elif mode == pr.TEST_REPLAY and arg > 0:
            f.replay_after_s, f.replay_age_s, self._replayed = t, arg * 1e-3, False
        else:
            return False
        return True

    def _active(self, mode, t):
        e = self._tests.get(mode)
        return e is not None and t < e[0]

    def start(self, now: float):
        self.t0 = now

    def _t(self, now):
        return now - self.t0

    # ---------------------------------------------------------------- port
    def port_up(self, now: float) -> bool:
        t, f = self._t(now), self.f
        if f.disconnect_after_s is not None and t >= f.disconnect_after_s and (
                f.reconnect_after_s is None or t < f.disconnect_after_s + f.reconnect_after_s):
            return False
        if self._reset_at is not None and f.reset_reenumerate and \
                t < self._reset_at + f.reenumerate_s:
            return False
        return True

    def clear_queues(self):
        """The port went away: what was queued for it is lost."""
        self.control.clear()
        self.telemetry.clear()
        self.delay_line.clear()
        self._prev_tail = b""

    # ---------------------------------------------------------------- receive
    def receive(self, data: bytes, now: float):
        self._now = now
        t, f = self._t(now), self.f
        if _after(t, f.deaf_after_s) and t < f.deaf_after_s + f.deaf_for_s:
            self.stats.rx_ignored_bytes += len(data)
            return
        for builder, args in self.fw.receive(data):
            self._send(builder, args, now)

    # ---------------------------------------------------------------- tick
    def tick(self, now: float):
        t, f = self._t(now), self.f
        if (_after(t, f.reset_after_s) and self._reset_at is None) or self._reset_now:
            test, self._reset_now = self._reset_now, False
            self._reset_at = t
            self.fw.reboot()
            self.seq = 0
            self.stats.resets += 1
            if f.reset_reenumerate and not test:   # (a requested reset's ACK goes out)
                self.clear_queues()
        self.stats.ticks += 1
        for builder, args in self.fw.tick():
            if builder is pr.telemetry or builder is pr.telemetry_frame:
                builder, args = self._telemetry_faults(builder, args, t)
            self._send(builder, args, now)

    def _telemetry_faults(self, builder, args, t):
        """(builder, args) of a telemetry frame after the clock-freeze and NaN faults; a
        frame encoded by the firmware (``pr.telemetry_frame``) is decoded only when one
        of them is on."""
        f = self.f
        freeze = _after(t, f.freeze_clock_after_s) or self._active(pr.TEST_FREEZE_CLOCK, t)
        nan = _after(t, f.nan_after_s) or self._active(pr.TEST_NAN_TELEMETRY, t)
        if not freeze:
            self._frozen_us = None
        if not (freeze or nan):
            return builder, args
        args = list(pr.telemetry_args(args[0]) if builder is pr.telemetry_frame else args)
        if freeze:
            self._frozen_us = args[1] if self._frozen_us is None else self._frozen_us
            args[1] = self._frozen_us
        if nan:
            args[-1] = [float("nan")] * len(args[-1])
        return pr.telemetry, tuple(args)

    # ---------------------------------------------------------------- transmit
    def _send(self, builder, args, now):
        data = builder(self.seq, *args)
        if self.fw.version != pr.PROTOCOL_VERSION:   # a device speaking another version
            data = pr.encode_frame(data[4], self.seq, data[8:-2], self.fw.version)
        self.seq = (self.seq + 1) & 0xFFFF
        mid = data[4]
        if self._lost.get(mid, 0) > 0:                 # lose_faults / lose_acks
            self._lost[mid] -= 1
            self.stats.lost_control_frames += 1
            return
        t, f = self._t(now), self.f
        is_tel = builder is pr.telemetry or builder is pr.telemetry_frame
        self.stats.frames_sent += 1
        self.unwrapped += 1
        data, intact = self._damage(data)
        if _after(t, f.truncate_after_s) and not self._truncated:
            self._truncated = True
            data, intact = data[:pr.HEADER_SIZE + 2], False
            self._silent_until = t + f.silence_s
        release = now + (self.rng.random() * f.jitter_ms * 1e-3 if f.jitter_ms else 0.0)
        if is_tel:
            self.stats.telemetry_sent += 1
            if not intact:
                self.stats.damaged_telemetry += 1
            lane = self.telemetry
            if _after(t, f.delay_telemetry_after_s):
                release += f.delay_telemetry_s
                lane = self.delay_line
            self._history.append((t, data))
            if _after(t, f.replay_after_s) and not self._replayed:
                self._replayed = True
                old = next((d for ts, d in self._history if ts >= t - f.replay_age_s), None)
                if old is not None:
                    self._enqueue(lane, release, old, None)
            self._rep = (self._tests[pr.TEST_REPEAT_TELEMETRY][1]
                         if self._active(pr.TEST_REPEAT_TELEMETRY, t)
                         else max(1, f.repeat_telemetry))
            for k in range(self._rep):
                self._enqueue(lane, release, data,
                              self.unwrapped if (intact and k == 0) else None)
        else:
            self._enqueue(self.control, release, data, None)

    def _enqueue(self, lane, release, data, intact_seq):
        if lane and release < lane[-1][0]:
            release = lane[-1][0]                  # order kept within a lane
        lane.append([release, data, intact_seq])
        if lane is self.telemetry and len(lane) > T.TX_TELEMETRY_FRAMES * self._rep:
            lane.popleft()                         # the oldest telemetry goes first
            self.stats.tx_overflow_frames += 1

    def _damage(self, data):
        """(bytes, intact) after the corruption and byte-loss models."""
        f = self.f
        intact = True
        if f.corrupt_rate and self.rng.random() < f.corrupt_rate:
            b = bytearray(data)
            k = self.rng.randrange(len(b))
            b[k] ^= 1 << self.rng.randrange(8)
            data = bytes(b)
            self.stats.corrupted_frames += 1
            intact = False
        tail = b""
        if f.drop_rate:
            keep = bytearray()
            dropped = []
            for k, byte in enumerate(data):
                if self.rng.random() < f.drop_rate:
                    self.stats.dropped_bytes += 1
                    dropped.append(k)
                else:
                    keep.append(byte)
            if dropped:
                m = len(dropped)
                if intact and dropped == list(range(len(data) - m, len(data))):
                    tail = data[-m:]  # only its last bytes are gone
                intact = False
            data = bytes(keep)
        # A frame whose only damage is its last m bytes, followed by a frame that starts
        # with those very bytes, reads as that frame intact followed by this one damaged
        # (the receiver cannot tell): count this one as damaged.
        if self._prev_tail and data.startswith(self._prev_tail):
            if intact:
                self.stats.shadowed_frames += 1
            intact = False
        self._prev_tail = tail
        return data, intact

    def take_frames(self, now: float, limit: int | None = None) -> list[tuple[bytes, int | None]]:
        """The released frames to write now, control lane first, ``limit`` bytes at most
        (the last frame may pass it): (bytes, the unwrapped sequence number of an intact
        telemetry frame or None).  The caller counts a frame intact once it is written
        (``stats.add_intact``)."""
        if self._t(now) < self._silent_until:
            return []
        out, size = [], 0
        for lane in (self.control, self.telemetry, self.delay_line):
            while lane and lane[0][0] <= now and (limit is None or size < limit):
                _, data, tel = lane.popleft()
                out.append((data, tel))
                size += len(data)
        return out

    def take(self, now: float, limit: int | None = None) -> bytes:
        """The released bytes to write now, control lane first, at most ``limit``; their
        intact telemetry counted as written (an in-process link delivers them at once)."""
        frames = self.take_frames(now, limit)
        for _, tel in frames:
            if tel is not None:
                self.stats.add_intact(tel)
        return b"".join(data for data, _ in frames)
