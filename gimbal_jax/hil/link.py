"""The serial link of the host (no JAX): a pyserial port, the frame decoder and
its counters, sequence numbers, the host's clock; every port failure becomes
:class:`LinkError`.

Ports are whatever ``serial.serial_for_url`` opens: a device path,
``socket://host:port``, a pseudo-terminal.  :class:`SerialLink` keeps the byte I/O in
three methods (``_open_port``, ``_write``, ``_read_bytes``) and the clock in two
(``now``, ``sleep``), so an in-process link (``hil/loopback.py``) replaces just those.
"""
from __future__ import annotations

import time

from .. import GimbalJaxError
from . import protocol as pr

__all__ = ["LinkError", "LinkFault", "SerialLink"]


class LinkError(GimbalJaxError):
    """The port could not be opened, vanished, or the device stopped answering
    (the host reconnects)."""


class LinkFault(GimbalJaxError):
    """The link carries frames but they cannot be trusted: another protocol version or
    shape, a frozen / backwards / jumping device clock, stale telemetry, round trips
    over their bound.  ``name`` is the fault's short name; the run stops (no
    reconnect: a reopened port would bring the same device)."""

    def __init__(self, name: str, detail: str):
        super().__init__(detail)
        self.name = name


_COUNTERS = ("crc_errors", "resyncs", "bad_headers", "timeouts")


class SerialLink:
    """One port and its decoder; counters survive reopening."""

    def __init__(self, opts):
        self.opts = opts
        self.ser = None
        self.decoder = pr.FrameDecoder()
        self.seq = 0
        self.totals = dict.fromkeys(_COUNTERS, 0)
        self.foreign_version = None

    # ---------------------------------------------------------------- clock
    def now(self) -> float:
        """Host seconds (monotonic)."""
        return time.perf_counter()

    def sleep(self, s: float):
        time.sleep(s)

    # ---------------------------------------------------------------- port
    def _open_port(self):
        import serial

        try:
            self.ser = serial.serial_for_url(self.opts.port, baudrate=self.opts.baud,
                                             timeout=0.002, write_timeout=0.5)
        except (serial.SerialException, OSError, ValueError) as e:
            self.ser = None
            raise LinkError(f"cannot open port {self.opts.port!r}: {_short(e)}") from None
        try:
            self.ser.reset_input_buffer()
        except Exception:
            pass

    def _write(self, data: bytes):
        import serial

        try:
            self.ser.write(data)
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"write failed: {_short(e)}") from None

    def _read_bytes(self) -> bytes:
        import serial

        try:
            n = self.ser.in_waiting
            if n:
                return self.ser.read(n)
            data = self.ser.read(1)            # blocks until a byte comes (or the timeout)
            n = self.ser.in_waiting if data else 0
            return data + self.ser.read(n) if n else data   # the rest of what came with it
        except (serial.SerialException, OSError, TypeError) as e:
            raise LinkError(f"read failed: {_short(e)}") from None

    def open(self):
        self._open_port()
        self._fold()
        self.decoder = pr.FrameDecoder()

    def _fold(self):
        d = self.decoder
        for k in _COUNTERS:
            self.totals[k] += getattr(d, k)
            setattr(d, k, 0)
        self.foreign_version = d.foreign_version or self.foreign_version

    def close(self):
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:
                pass
            self.ser = None

    def send(self, data: bytes):
        if self.ser is None:
            raise LinkError("port closed")
        self._write(data)

    def next_seq(self):
        s = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        return s

    def read(self) -> list[pr.Frame]:
        """Frames decoded from what arrived; a partial frame is dropped after the
        inter-byte timeout of silence (only an empty read is evidence of silence: a
        host that was descheduled reads late bytes that arrived in time)."""
        if self.ser is None:
            raise LinkError("port closed")
        data = self._read_bytes()
        now = self.now()
        if not data:
            return self.decoder.expire(now)
        return self.decoder.feed(data, now)

    def counters(self) -> dict:
        """crc_errors, resyncs, bad_headers, timeouts (partial frames dropped), over
        every port opened."""
        return {k: self.totals[k] + getattr(self.decoder, k) for k in _COUNTERS}

    def foreign(self):
        """The last other protocol version a header announced, or None."""
        return self.decoder.foreign_version or self.foreign_version


def _short(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__
