"""The virtual device in-process (no JAX, no pty): a host link whose other end is a
:class:`~gimbal_jax.hil.transport.DeviceTransport`, on a simulated clock.

:class:`LoopbackLink` replaces :class:`~gimbal_jax.hil.link.SerialLink`'s byte I/O and
clock: every read advances the clock by one device period, ticks the device once and
returns what it sent; ``sleep`` ticks it with the host silent.  Host time is then
device time (× speed), the host's compute costs no simulated time, and a run is
deterministic and as fast as the firmware steps — for tests of the host's rules
against every device misbehaviour of :class:`~gimbal_jax.hil.transport.Faults`.  The
port "vanishes" while the transport says so (``port_up``).  Device side of the room:
the host modules never import it; a caller hands it to ``run_hil(..., link=...)``.
"""
from __future__ import annotations

from .link import LinkError, SerialLink
from .transport import DeviceTransport, Faults

__all__ = ["LoopbackLink"]


class LoopbackLink(SerialLink):
    """A :class:`SerialLink` wired to ``firmware`` through a fault-injecting transport."""

    def __init__(self, opts, firmware, faults: Faults | None = None):
        super().__init__(opts)
        self.fw = firmware
        self.tx = DeviceTransport(firmware, faults)
        self.clock = 0.0
        self.tx.start(0.0)
        self._open = False

    # ---------------------------------------------------------------- clock
    def now(self) -> float:
        return self.clock

    def _tick(self):
        self.clock += self.fw.dt
        self.tx.tick(self.clock)
        if not self.tx.port_up(self.clock):
            if self._open:
                self.ser = None
            self._open = False
            self.tx.clear_queues()

    def sleep(self, s: float):
        for _ in range(max(1, int(round(s / self.fw.dt)))):
            self._tick()

    # ---------------------------------------------------------------- port
    def _open_port(self):
        if not self.tx.port_up(self.clock):
            raise LinkError(f"cannot open port {self.opts.port!r}: no such device")
        self.tx.clear_queues()      # reset_input_buffer
        self._open = True
        self.ser = self

    def _write(self, data: bytes):
        if not self._open:
            raise LinkError("write failed: the device went away")
        self.tx.receive(data, self.clock)

    def _read_bytes(self) -> bytes:
        if not self._open:
            raise LinkError("read failed: the device went away")
        self._tick()
        if not self._open:
            raise LinkError("read failed: the device went away")
        return self.tx.take(self.clock)

    def close(self):
        self._open = False
        self.ser = None
