"""The virtual device's pty server (no JAX): :class:`~gimbal_jax.hil.device.Firmware`
served on the master side of a real pseudo-terminal, with fault injection.

In real time or ``speed`` times faster, with optional fault injection
(:class:`Faults`) on what it transmits.  With ``link`` it keeps a symlink to the
pty slave, which it removes on a simulated unplug and re-creates (pointing at a
fresh pty) when the device "comes back".
"""
from __future__ import annotations

import json
import math
import os
import random
import signal
import time
import tty
from dataclasses import dataclass, field


from . import protocol as pr
from .device import Firmware

__all__ = ["DeviceStats", "Faults", "VirtualDevice", "write_stats"]


@dataclass
class Faults:
    """Fault injection on the device's transmit side.

    corrupt_rate: probability per frame that one byte is flipped; drop_rate:
    probability per byte that it is dropped; jitter_ms: each frame is delayed by
    U(0, jitter) ms (order kept); disconnect_after_s: wall seconds after start at
    which the port vanishes, for ``reconnect_after_s`` (None: never comes back);
    stuck_encoder_after_s: device seconds after which joint 0's counts freeze."""

    corrupt_rate: float = 0.0
    drop_rate: float = 0.0
    jitter_ms: float = 0.0
    disconnect_after_s: float | None = None
    reconnect_after_s: float | None = None
    stuck_encoder_after_s: float | None = None
    seed: int = 0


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
    rx_frames: int = 0
    rx_crc_errors: int = 0
    rx_resyncs: int = 0
    overruns: int = 0
    disconnects: int = 0
    wall_s: float = 0.0
    #: unwrapped sequence numbers of telemetry frames written intact, as [first, last] runs
    intact_telemetry_runs: list = field(default_factory=list)

    def add_intact(self, seq: int):
        r = self.intact_telemetry_runs
        if r and r[-1][1] == seq - 1:
            r[-1][1] = seq
        else:
            r.append([seq, seq])


class VirtualDevice:
    """Firmware served on a pseudo-terminal.  ``open()`` returns the port path
    (the symlink ``link`` if given, else the pty slave); ``serve()`` runs until
    ``stop()``, a signal, or ``max_s`` wall seconds."""

    def __init__(self, firmware: Firmware, speed: float = 1.0, faults: Faults | None = None,
                 link: str | None = None, max_s: float | None = None):
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError("speed must be a positive number")
        self.fw = firmware
        self.speed = speed
        self.faults = faults or Faults()
        self.link = link
        self.max_s = max_s
        self.rng = random.Random(self.faults.seed)
        self.decoder = pr.FrameDecoder()
        self.seq = 0
        self.master = self.slave = None
        self.stats = DeviceStats()
        self.queue = []           # [release_time, bytes, intact telemetry seq or None]
        self.pending = b""
        self.unsent = []
        self._prev_tail = b""
        self._stop = False

    # ---------------------------------------------------------------- port
    def open(self) -> str:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no line discipline on the device's bytes
        os.set_blocking(self.master, False)
        name = os.ttyname(self.slave)
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            if os.path.lexists(tmp):
                os.unlink(tmp)
            os.symlink(name, tmp)
            os.replace(tmp, self.link)
            return self.link
        return name

    def close(self):
        for fd in (self.master, self.slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self.master = self.slave = None
        self.queue.clear()
        self.pending = b""
        self._prev_tail = b""
        if self.link and os.path.lexists(self.link):
            try:
                os.unlink(self.link)
            except OSError:
                pass

    def stop(self, *_):
        self._stop = True

    # ---------------------------------------------------------------- transmit
    def _send(self, builder, args, now):
        data = builder(self.seq, *args)
        self.seq = (self.seq + 1) & 0xFFFF
        self.stats.frames_sent += 1
        is_tel = builder is pr.telemetry
        self._unwrapped = getattr(self, "_unwrapped", -1) + 1
        intact = True
        f = self.faults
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
        if is_tel:
            self.stats.telemetry_sent += 1
            if not intact:
                self.stats.damaged_telemetry += 1
        release = now + (self.rng.random() * f.jitter_ms * 1e-3 / self.speed if f.jitter_ms
                         else 0.0)
        if self.queue and release < self.queue[-1][0]:
            release = self.queue[-1][0]
        self.queue.append([release, data, self._unwrapped if (is_tel and intact) else None])

    def _flush(self, now):
        while self.queue and self.queue[0][0] <= now:
            _, data, tel = self.queue.pop(0)
            if len(self.pending) > 2048:  # nobody reading: drop (and count) what is stale
                self.stats.tx_overflow_frames += 1
                continue
            self.pending += data
            if tel is not None:
                self.stats.add_intact(tel)
        if self.pending:
            try:
                k = os.write(self.master, self.pending[:4096])
                self.pending = self.pending[k:]
            except (BlockingIOError, InterruptedError):
                pass

    def _receive(self):
        while True:
            try:
                data = os.read(self.master, 4096)
            except (BlockingIOError, InterruptedError):
                return
            except OSError:
                return
            if not data:
                return
            frames = self.decoder.feed(data)
            if frames and self.unsent:  # the host talks again: report latched faults
                for builder, args in self.unsent:
                    self._send(builder, args, time.perf_counter())
                self.unsent.clear()
            for frame in frames:
                self.stats.rx_frames += 1
                for builder, args in self.fw.handle(frame):
                    self._send(builder, args, time.perf_counter())

    # ---------------------------------------------------------------- loop
    def serve(self) -> DeviceStats:
        if self.master is None:
            self.open()
        f = self.faults
        start = time.perf_counter()
        period = self.fw.dt / self.speed
        deadline = start
        unplugged_at = None
        while not self._stop:
            now = time.perf_counter()
            if self.max_s is not None and now - start >= self.max_s:
                break
            if (unplugged_at is None and f.disconnect_after_s is not None
                    and now - start >= f.disconnect_after_s and self.stats.disconnects == 0):
                self.close()
                self.stats.disconnects += 1
                unplugged_at = now
                if f.reconnect_after_s is None:
                    break
            if unplugged_at is not None and now - unplugged_at >= f.reconnect_after_s:
                self.decoder = pr.FrameDecoder()
                self.open()
                unplugged_at = None

            if self.master is not None:
                self._receive()
            for builder, args in self.fw.tick():
                if self.master is not None:
                    self._send(builder, args, now)
                elif builder is pr.fault:  # latched: reported once the port is back
                    self.unsent.append((builder, args))
            self.stats.ticks += 1
            if self.master is not None:
                self._flush(time.perf_counter())
            deadline += period
            now = time.perf_counter()
            if deadline > now:
                time.sleep(deadline - now)
            elif now - deadline > 0.05:
                self.stats.overruns += 1
                deadline = now
        self.stats.wall_s = time.perf_counter() - start
        d = self.decoder.stats()
        self.stats.rx_crc_errors, self.stats.rx_resyncs = d["crc_errors"], d["resyncs"]
        return self.stats

    def install_signal_handlers(self):
        signal.signal(signal.SIGTERM, self.stop)
        signal.signal(signal.SIGINT, self.stop)


def write_stats(path: str, stats: DeviceStats, fw: Firmware) -> None:
    d = dict(stats.__dict__)
    d["device_time_s"] = fw.t
    d["tick_rate_hz"] = stats.ticks / stats.wall_s if stats.wall_s > 0 else None
    d["limit_clamps"] = fw.limit_clamps
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(d, fh)
    os.replace(tmp, path)
