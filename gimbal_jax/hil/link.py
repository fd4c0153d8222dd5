"""The serial link of the host (no JAX): a pyserial port, the frame decoder and
its counters, sequence numbers; every port failure becomes :class:`LinkError`.

Ports are whatever ``serial.serial_for_url`` opens: a device path,
``socket://host:port``, a pseudo-terminal.
"""
from __future__ import annotations

from .. import GimbalJaxError
from . import protocol as pr

__all__ = ["LinkError", "SerialLink"]


class LinkError(GimbalJaxError):
    """The port could not be opened, vanished, or the device stopped answering."""



class SerialLink:
    """One port and its decoder; counters survive reopening."""

    def __init__(self, opts):
        self.opts = opts
        self.ser = None
        self.decoder = pr.FrameDecoder()
        self.seq = 0
        self.crc_errors = self.resyncs = 0

    def open(self):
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
        self._fold()
        self.decoder = pr.FrameDecoder()

    def _fold(self):
        self.crc_errors += self.decoder.crc_errors
        self.resyncs += self.decoder.resyncs
        self.decoder.crc_errors = self.decoder.resyncs = 0

    def close(self):
        if self.ser is not None:
            try:
                self.ser.close()
            except Exception:
                pass
            self.ser = None

    def send(self, data: bytes):
        import serial

        if self.ser is None:
            raise LinkError("port closed")
        try:
            self.ser.write(data)
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"write failed: {_short(e)}") from None

    def next_seq(self):
        s = self.seq
        self.seq = (self.seq + 1) & 0xFFFF
        return s

    def read(self) -> list[pr.Frame]:
        import serial

        if self.ser is None:
            raise LinkError("port closed")
        try:
            n = self.ser.in_waiting
            data = self.ser.read(n if n else 1)
        except (serial.SerialException, OSError, TypeError) as e:
            raise LinkError(f"read failed: {_short(e)}") from None
        return self.decoder.feed(data) if data else []

    def counters(self):
        return (self.crc_errors + self.decoder.crc_errors, self.resyncs + self.decoder.resyncs)


def _short(e) -> str:
    return " ".join(str(e).split()) or type(e).__name__

