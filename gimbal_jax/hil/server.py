"""The virtual device's pty server (no JAX): :class:`~gimbal_jax.hil.device.Firmware`
served on the master side of a real pseudo-terminal, through the fault-injecting
:class:`~gimbal_jax.hil.transport.DeviceTransport`.

In real time or ``speed`` times faster.  With ``link`` it keeps a symlink to the pty
slave, which it removes on a simulated unplug or re-enumeration and re-creates
(pointing at a fresh pty) when the device "comes back".
"""
from __future__ import annotations

import json
import math
import os
import select
import signal
import time
import tty

from . import timing as T
from .device import Firmware
from .transport import DeviceStats, DeviceTransport, Faults

__all__ = ["DeviceStats", "Faults", "VirtualDevice", "write_stats"]

#: bytes taken from the transport per control period at most, and only once the last
#: batch is in the pty: what does not fit waits in the transport's lanes, where the
#: oldest telemetry is dropped first (a large buffer here would hold old telemetry
#: ahead of the new, and ahead of INFO)
_WRITE_CHUNK = 1024
#: s the server waits for the port to take the rest of a frame it has begun writing
#: (half the receiver's inter-byte timeout, which would drop the frame); a telemetry frame
#: whose last byte went out later than this after its first is counted stalled, not intact
#: (the receiver read its head no earlier than it was written, so a frame finished within
#: this window cannot have met the host's timeout)
_FINISH_FRAME_S = T.INTER_BYTE_TIMEOUT_S / 2

#: lag behind real time (s) caught up by back-to-back control periods; beyond it the
#: periods are skipped.  Half the stale age: a starved virtual device never looks stale
_CATCH_UP_S = 0.02


class _Frame:
    """A frame of the server's pending bytes: bytes not yet written, its intact telemetry
    sequence number (or None), when its first byte went out (perf_counter s)."""
    __slots__ = ("left", "seq", "t_first")

    def __init__(self, size: int, seq):
        self.left, self.seq, self.t_first = size, seq, None


class VirtualDevice:
    """Firmware served on a pseudo-terminal.  ``open()`` returns the port path
    (the symlink ``link`` if given, else the pty slave); ``serve()`` runs until
    ``stop()``, a signal, or ``max_s`` wall seconds."""

    def __init__(self, firmware: Firmware, speed: float = 1.0, faults: Faults | None = None,
                 link: str | None = None, max_s: float | None = None,
                 simulated_clock: bool = False):
        if not (math.isfinite(speed) and speed > 0):
            raise ValueError("speed must be a positive number")
        self.fw = firmware
        self.speed = speed
        self.faults = faults or Faults()
        self.tx = DeviceTransport(firmware, self.faults, speed)
        #: simulated_clock: the device clock is the count of periods stepped (a plant
        #: twin slower than real time slows the loop down, it does not skip periods);
        #: INFO then says clock scale 0 and the host checks no age against real time
        self.simulated_clock = simulated_clock
        if simulated_clock:
            firmware.clock_scale = 0.0
        self.stats = self.tx.stats
        self.link = link
        self.max_s = max_s
        self.master = self.slave = None
        self.pending = b""
        self.frames: list[_Frame] = []   # the frames of ``pending``, in order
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
        self.tx.clear_queues()
        self.pending = b""
        self.frames = []
        if self.link and os.path.lexists(self.link):
            try:
                os.unlink(self.link)
            except OSError:
                pass

    def stop(self, *_):
        self._stop = True

    # ---------------------------------------------------------------- i/o
    def _flush(self, now):
        if not self.pending:
            taken = self.tx.take_frames(now, _WRITE_CHUNK)
            self.pending = b"".join(data for data, _ in taken)
            self.frames = [_Frame(len(data), seq) for data, seq in taken]
        t_end = None
        while self.pending:
            try:
                k = os.write(self.master, self.pending)
            except (BlockingIOError, InterruptedError):
                k = 0
            self.pending = self.pending[k:]
            if k:
                self._written(k, time.perf_counter())
            if not self.pending or (k == 0 and t_end is None):
                return   # all out, or nothing begun: the rest waits for the next period
            # part of a frame is out (the port was full: a host behind in its reads): its
            # tail must not wait a period, or a starved process longer — the host would
            # take the silence for a sender gone quiet (INTER_BYTE_TIMEOUT_S) and drop a
            # frame written intact.  Wait for the port instead, at most _FINISH_FRAME_S.
            if t_end is None:
                t_end = time.perf_counter() + _FINISH_FRAME_S
            left = t_end - time.perf_counter()
            if left <= 0:
                return
            try:
                select.select([], [self.master], [], left)
            except (OSError, ValueError):
                return

    def _written(self, k: int, t: float):
        """``k`` more bytes of ``pending`` went out at ``t``: the telemetry frames they
        complete count intact, or stalled where their bytes spanned over _FINISH_FRAME_S."""
        done = 0
        for f in self.frames:
            if not k:
                break
            if f.t_first is None:
                f.t_first = t
            m = min(k, f.left)
            f.left -= m
            k -= m
            if f.left:
                break
            done += 1
            if f.seq is not None:
                if t - f.t_first <= _FINISH_FRAME_S:
                    self.stats.add_intact(f.seq)
                else:
                    self.stats.stalled_telemetry += 1
        del self.frames[:done]

    def _receive(self, now):
        while True:
            try:
                data = os.read(self.master, 4096)
            except (BlockingIOError, InterruptedError, OSError):
                return
            if not data:
                return
            self.tx.receive(data, now)

    # ---------------------------------------------------------------- loop
    def serve(self) -> DeviceStats:
        if self.master is None:
            self.open()
        start = time.perf_counter()
        self.tx.start(start)
        period = self.fw.dt / self.speed
        deadline = start
        while not self._stop:
            now = time.perf_counter()
            if self.max_s is not None and now - start >= self.max_s:
                break
            up = self.tx.port_up(now)
            if not up and self.master is not None:
                self.close()
                self.stats.disconnects += 1
                if self.faults.reconnect_after_s is None and not self.faults.reset_reenumerate:
                    break
            elif up and self.master is None:
                self.open()
            if self.master is not None:
                self._receive(now)
            self.tx.tick(now)
            deadline += period
            if self.master is None:
                self.tx.clear_queues()
            else:
                self._flush(time.perf_counter())
            now = time.perf_counter()
            if deadline > now:
                time.sleep(deadline - now)
            elif self.simulated_clock and now - deadline > _CATCH_UP_S:
                self.stats.overruns += 1
                self.fw.overrun = True
                deadline = now
            elif now - deadline > _CATCH_UP_S:
                # the device clock keeps to real time as a hardware timer does (the host
                # checks it): a lag up to _CATCH_UP_S is caught up by back-to-back periods,
                # a longer one (a starved or stopped process) skips periods (FLAG_OVERRUN)
                k = int((now - deadline) / period)
                self.fw.skip(k)
                self.stats.overruns += k
                deadline += k * period
        self.stats.wall_s = time.perf_counter() - start
        d = self.fw.decoder.stats()
        self.stats.rx_crc_errors, self.stats.rx_resyncs = d["crc_errors"], d["resyncs"]
        self.stats.rx_timeouts = d["timeouts"]
        return self.stats

    def install_signal_handlers(self):
        signal.signal(signal.SIGTERM, self.stop)
        signal.signal(signal.SIGINT, self.stop)


def write_stats(path: str, stats: DeviceStats, fw: Firmware) -> None:
    d = dict(stats.__dict__)
    d["device_time_s"] = fw.t
    d["tick_rate_hz"] = stats.ticks / stats.wall_s if stats.wall_s > 0 else None
    d["limit_clamps"] = fw.limit_clamps
    d["boot_id"] = fw.boot_id
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(d, fh)
    os.replace(tmp, path)
