"""Framed serial protocol between the host and the gimbal's motor controller (no JAX).

Frame layout (all multi-byte fields little-endian)::

    offset size  field
    0      2     start marker      A5 5A
    2      1     protocol version  01
    3      1     payload length L  0 … MAX_PAYLOAD (128)
    4      1     message id
    5      2     sequence number   u16, per sender, +1 per frame, wraps at 65536
    7      1     header check      CRC-8 (poly 0x07, init 0x00) of bytes 2…6
    8      L     payload
    8+L    2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection,
                 no final xor; check value of "123456789" is 0x29B1) of bytes 2…8+L-1

The header check is verified before the length is trusted; a length above
MAX_PAYLOAD or an unknown version is rejected the same way.  A receiver
(:class:`FrameDecoder`) that meets garbage, a bad header, a bad CRC or a
truncated frame drops one byte and resynchronises on the next start marker,
counting each event, so one bad byte costs at most the frame it hit.  A frame
is decoded at the latest MAX_FRAME bytes after it ends (a false header that
claims a long payload holds the scan until that many bytes have arrived).

Example: HEARTBEAT (id 0x05), sequence 1, empty payload::

    A5 5A 01 00 05 01 00 B7 F9 17
    ^^^^^ ver len id  seq   h8 crc16(LE)

Example: SET_POINT (id 0x01), sequence 2, two joints, t = 20000 µs,
q = (0.5, -0.25) rad, q̇ = (1.0, 0.0) rad/s::

    A5 5A 01 15 01 02 00 0A | 20 4E 00 00 02 | 00 00 00 3F 00 00 80 BE
    00 00 80 3F 00 00 00 00 | 22 93

Messages (payload layouts, ``n`` = number of joints, f4 = float32):

host → device
  SET_POINT  0x01  u32 t_us (device time the setpoint is valid at), u8 n,
                   f4[n] q rad, f4[n] q̇ rad/s (rate feed-forward)
  SET_GAINS  0x02  u8 n, f4[9][n] gains in GAIN_NAMES order (units there)
  ENABLE     0x03  —
  DISABLE    0x04  —
  HEARTBEAT  0x05  —
device → host
  TELEMETRY  0x81  u32 t_us device time, u16 flags (FLAG_*), u16 last SET_POINT
                   sequence applied (round-trip echo), u8 n, i4[n] encoder counts,
                   f4[n] gyro rate rad/s (FLAG_GYRO), f4[n] commanded voltage V,
                   f4[n] motor current A
  ACK        0x82  u8 message id, u16 sequence acknowledged
  NACK       0x83  u8 message id, u16 sequence, u8 reason (NACK_*)
  FAULT      0x84  u8 code (FAULT_*), u16 flags, u32 t_us
"""
from __future__ import annotations

import binascii
import struct
from typing import NamedTuple

import numpy as np

from .. import GimbalJaxError

__all__ = ["ACK", "DISABLE", "ENABLE", "FAULT", "FAULT_NAMES", "Frame", "FrameDecoder",
           "GAIN_NAMES", "HEADER_SIZE", "HEARTBEAT", "MAX_FRAME", "MAX_PAYLOAD", "MESSAGE_NAMES",
           "NACK", "PROTOCOL_VERSION", "ProtocolError", "SET_GAINS", "SET_POINT", "START",
           "SeqTracker", "TELEMETRY", "crc8", "crc16", "decode_payload", "encode_frame"]

START = b"\xA5\x5A"
PROTOCOL_VERSION = 1
MAX_PAYLOAD = 128
HEADER_SIZE = 8
MAX_FRAME = HEADER_SIZE + MAX_PAYLOAD + 2

SET_POINT, SET_GAINS, ENABLE, DISABLE, HEARTBEAT = 0x01, 0x02, 0x03, 0x04, 0x05
TELEMETRY, ACK, NACK, FAULT = 0x81, 0x82, 0x83, 0x84
MESSAGE_NAMES = {SET_POINT: "SET_POINT", SET_GAINS: "SET_GAINS", ENABLE: "ENABLE",
                 DISABLE: "DISABLE", HEARTBEAT: "HEARTBEAT", TELEMETRY: "TELEMETRY",
                 ACK: "ACK", NACK: "NACK", FAULT: "FAULT"}

#: telemetry status flags
FLAG_ENABLED, FLAG_HOLD, FLAG_AT_LIMIT, FLAG_SATURATED, FLAG_GYRO, FLAG_FAULT, FLAG_OVERRUN = (
    1, 2, 4, 8, 16, 32, 64)
#: fault codes
FAULT_WATCHDOG, FAULT_ENCODER, FAULT_LIMIT = 1, 2, 3
FAULT_NAMES = {FAULT_WATCHDOG: "watchdog (no heartbeat)", FAULT_ENCODER: "encoder stuck",
               FAULT_LIMIT: "joint limit"}
#: NACK reasons
NACK_BAD_PAYLOAD, NACK_NOT_FINITE, NACK_UNKNOWN, NACK_FAULTED = 1, 2, 3, 4

#: controller gains of SET_GAINS, in order (units: 1/s, 1/s², V·s/rad, V/rad, –, –, Hz,
#: rad/s, V), as ``gimbal_jax.sim.controller.Gains``
GAIN_NAMES = ("kp_pos", "ki_pos", "kp_vel", "ki_vel", "k_ff", "k_emf", "vel_filter_hz",
              "omega_max", "v_max")


class ProtocolError(GimbalJaxError, ValueError):
    """A payload that does not match its message id's layout."""


class Frame(NamedTuple):
    msg_id: int
    seq: int
    payload: bytes


# --------------------------------------------------------------------------- checks

def _crc8_table():
    table = []
    for b in range(256):
        c = b
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
        table.append(c)
    return bytes(table)


_CRC8 = _crc8_table()


def crc8(data: bytes) -> int:
    """CRC-8 (poly 0x07, init 0, no reflection, no xorout) — the header check."""
    c = 0
    for b in data:
        c = _CRC8[c ^ b]
    return c


def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE: poly 0x1021, init 0xFFFF (``binascii.crc_hqx``)."""
    return binascii.crc_hqx(data, 0xFFFF)


# --------------------------------------------------------------------------- encode

_HDR = struct.Struct("<BBBH")


def encode_frame(msg_id: int, seq: int, payload: bytes = b"") -> bytes:
    """One frame's bytes (see the module docstring)."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    head = _HDR.pack(PROTOCOL_VERSION, len(payload), msg_id & 0xFF, seq & 0xFFFF)
    body = head + bytes((crc8(head),)) + payload
    return START + body + struct.pack("<H", crc16(body))


def _f4(values, n):
    a = np.asarray(values, dtype="<f4").reshape(-1)
    if a.shape[0] != n:
        raise ProtocolError(f"expected {n} values, got {a.shape[0]}")
    return a.tobytes()


def set_point(seq: int, t_us: int, q, qd) -> bytes:
    n = len(q)
    return encode_frame(SET_POINT, seq, struct.pack("<IB", t_us & 0xFFFFFFFF, n)
                        + _f4(q, n) + _f4(qd, n))


def set_gains(seq: int, gains: dict) -> bytes:
    rows = [np.asarray(gains[k], "<f4").reshape(-1) for k in GAIN_NAMES]
    n = rows[0].shape[0]
    return encode_frame(SET_GAINS, seq, struct.pack("<B", n) + b"".join(_f4(r, n) for r in rows))


def command(msg_id: int, seq: int) -> bytes:
    """ENABLE, DISABLE or HEARTBEAT (empty payload)."""
    return encode_frame(msg_id, seq, b"")


def telemetry(seq: int, t_us: int, flags: int, sp_seq: int, counts, gyro, voltage,
              current) -> bytes:
    n = len(counts)
    return encode_frame(TELEMETRY, seq, struct.pack("<IHHB", t_us & 0xFFFFFFFF, flags & 0xFFFF,
                                                    sp_seq & 0xFFFF, n)
                        + np.asarray(counts, "<i4").tobytes() + _f4(gyro, n)
                        + _f4(voltage, n) + _f4(current, n))


def ack(seq: int, msg_id: int, acked_seq: int) -> bytes:
    return encode_frame(ACK, seq, struct.pack("<BH", msg_id, acked_seq & 0xFFFF))


def nack(seq: int, msg_id: int, acked_seq: int, reason: int) -> bytes:
    return encode_frame(NACK, seq, struct.pack("<BHB", msg_id, acked_seq & 0xFFFF, reason))


def fault(seq: int, code: int, flags: int, t_us: int) -> bytes:
    return encode_frame(FAULT, seq, struct.pack("<BHI", code, flags & 0xFFFF,
                                                t_us & 0xFFFFFFFF))


# --------------------------------------------------------------------------- payloads

def _arrays(buf, off, n, kinds):
    out = []
    for k in kinds:
        a = np.frombuffer(buf, dtype=k, count=n, offset=off).astype(
            np.float64 if k == "<f4" else np.int64)
        out.append(a)
        off += 4 * n
    return out, off


def decode_payload(frame: Frame) -> dict:
    """The fields of a frame's payload as a dict; :class:`ProtocolError` if the
    payload does not match the layout of its message id."""
    p, mid = frame.payload, frame.msg_id
    try:
        if mid == SET_POINT:
            t_us, n = struct.unpack_from("<IB", p)
            _need(p, 5 + 8 * n)
            (q, qd), _ = _arrays(p, 5, n, ("<f4", "<f4"))
            return {"t_us": t_us, "q": q, "qd": qd}
        if mid == SET_GAINS:
            (n,) = struct.unpack_from("<B", p)
            _need(p, 1 + 36 * n)
            rows, _ = _arrays(p, 1, n, ("<f4",) * len(GAIN_NAMES))
            return dict(zip(GAIN_NAMES, rows))
        if mid in (ENABLE, DISABLE, HEARTBEAT):
            _need(p, 0)
            return {}
        if mid == TELEMETRY:
            t_us, flags, sp_seq, n = struct.unpack_from("<IHHB", p)
            _need(p, 9 + 16 * n)
            (counts, gyro, v, i), _ = _arrays(p, 9, n, ("<i4", "<f4", "<f4", "<f4"))
            return {"t_us": t_us, "flags": flags, "sp_seq": sp_seq, "counts": counts,
                    "gyro": gyro, "voltage": v, "current": i}
        if mid == ACK:
            _need(p, 3)
            m, s = struct.unpack("<BH", p)
            return {"msg_id": m, "seq": s}
        if mid == NACK:
            _need(p, 4)
            m, s, r = struct.unpack("<BHB", p)
            return {"msg_id": m, "seq": s, "reason": r}
        if mid == FAULT:
            _need(p, 7)
            c, f, t = struct.unpack("<BHI", p)
            return {"code": c, "flags": f, "t_us": t}
    except (struct.error, ValueError) as e:
        raise ProtocolError(f"{MESSAGE_NAMES.get(mid, hex(mid))}: bad payload ({e})") from None
    raise ProtocolError(f"unknown message id 0x{mid:02x}")


def _need(p, size):
    if len(p) != size:
        raise ProtocolError(f"payload of {len(p)} bytes, expected {size}")


# --------------------------------------------------------------------------- decode

class FrameDecoder:
    """Incremental receiver: ``feed(bytes) -> [Frame]``; never raises on any input.

    Counters: ``frames`` decoded, ``crc_errors`` (header check or CRC-16 failed),
    ``bad_headers`` (version or length out of range), ``resyncs`` (times bytes were
    skipped to reach a start marker), ``garbage_bytes`` (bytes skipped)."""

    def __init__(self):
        self.buf = bytearray()
        self.frames = 0
        self.crc_errors = 0
        self.header_errors = 0
        self.bad_headers = 0
        self.resyncs = 0
        self.garbage_bytes = 0

    def stats(self) -> dict:
        return {"frames": self.frames, "crc_errors": self.crc_errors,
                "header_errors": self.header_errors, "bad_headers": self.bad_headers,
                "resyncs": self.resyncs, "garbage_bytes": self.garbage_bytes}

    def _skip(self, k):
        del self.buf[:k]
        self.garbage_bytes += k

    def feed(self, data: bytes) -> list[Frame]:
        buf = self.buf
        buf += data
        out = []
        while True:
            i = buf.find(START)
            if i < 0:
                # keep a trailing first marker byte; the rest is garbage
                keep = 1 if buf[-1:] == START[:1] else 0
                if len(buf) - keep:
                    self.resyncs += 1
                    self._skip(len(buf) - keep)
                return out
            if i:
                self.resyncs += 1
                self._skip(i)
            if len(buf) < HEADER_SIZE:
                return out
            ver, length, mid, seq = _HDR.unpack_from(buf, 2)
            if crc8(bytes(buf[2:7])) != buf[7]:
                self.crc_errors += 1
                self.header_errors += 1
                self._skip(1)
                continue
            if ver != PROTOCOL_VERSION or length > MAX_PAYLOAD:
                self.bad_headers += 1
                self._skip(1)
                continue
            end = HEADER_SIZE + length + 2
            if len(buf) < end:
                return out
            body = bytes(buf[2:end - 2])
            if crc16(body) != buf[end - 2] | (buf[end - 1] << 8):
                self.crc_errors += 1
                self._skip(1)
                continue
            out.append(Frame(mid, seq, body[6:]))
            self.frames += 1
            del buf[:end]


class SeqTracker:
    """Sequence-gap detection for one sender: ``update(seq)`` returns the number of
    frames missing before ``seq`` (0 if none; a repeat or an old frame counts as 0 and
    is tallied in ``duplicates``).  ``gaps`` counts events, ``missing`` frames."""

    def __init__(self):
        self.last = None
        self.gaps = 0
        self.missing = 0
        self.duplicates = 0
        self.epoch = 0

    def reset(self):
        self.last = None

    def update(self, seq: int) -> int:
        if self.last is None:
            self.last = seq
            return 0
        d = (seq - self.last) & 0xFFFF
        if d == 0 or d > 0x8000:
            self.duplicates += 1
            return 0
        if seq < self.last:
            self.epoch += 1
        self.last = seq
        if d > 1:
            self.gaps += 1
            self.missing += d - 1
        return d - 1

    def unwrapped(self, seq: int) -> int:
        """seq + 65536 × wraps seen (after :meth:`update`)."""
        return self.epoch * 0x10000 + seq
