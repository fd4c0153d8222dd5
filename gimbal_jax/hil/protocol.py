"""Framed serial protocol between the host and the gimbal's motor controller (no JAX).

This module is the single source of the byte layout: :data:`LAYOUTS` describes every
message's payload, and the builders, :func:`decode_payload` and the specification's
byte vectors all come from it.

Frame layout (all multi-byte fields little-endian)::

    offset size  field
    0      2     start marker      A5 5A
    2      1     protocol version  02
    3      1     payload length L  0 … MAX_PAYLOAD (128)
    4      1     message id
    5      2     sequence number   u16, per sender, +1 per frame, wraps at 65536
    7      1     header check      CRC-8 (poly 0x07, init 0x00) of bytes 2…6
    8      L     payload
    8+L    2     CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection,
                 no final xor; check value of "123456789" is 0x29B1) of bytes 2…8+L-1

The header check is verified before the length is trusted; a length above
MAX_PAYLOAD or another protocol version is rejected the same way (a header whose
CRC-8 holds but whose version differs is counted in ``bad_headers`` and its version
remembered in ``foreign_version``, so a host can name both sides of a mismatch).
A receiver (:class:`FrameDecoder`) that meets garbage, a bad header, a bad CRC or a
truncated frame drops one byte and resynchronises on the next start marker, counting
each event; a partial frame is dropped after INTER_BYTE_TIMEOUT_S of silence
(:meth:`FrameDecoder.expire`).

Example: HEARTBEAT (id 0x05), sequence 1, empty payload::

    A5 5A 02 00 05 01 00 11 35 0C
    ^^^^^ ver len id  seq   h8 crc16(LE)

Example: HELLO (id 0x06), sequence 0, version 2::

    A5 5A 02 01 06 00 00 AF 02 0A 34

Example: SET_POINT (id 0x01), sequence 2, two joints, t = 20000 µs,
q = (0.5, -0.25) rad, q̇ = (1.0, 0.0) rad/s::

    A5 5A 02 15 01 02 00 AC | 20 4E 00 00 02 | 00 00 00 3F 00 00 80 BE
    00 00 80 3F 00 00 00 00 | 41 00

Messages (payload layouts, ``n`` = number of joints ≤ MAX_JOINTS, f4 = float32,
i4 = int32; see :data:`LAYOUTS`):

host → device
  SET_POINT   0x01  u32 t_us (device time the setpoint is valid at), u8 n,
                    f4[n] q rad, f4[n] q̇ rad/s (rate feed-forward)
  SET_GAINS   0x02  u8 controller (CONTROLLER_*), u8 first gain index, u8 count k,
                    u8 n, u8 last (1: this part completes the set, apply it),
                    f4[k·n] values, gain-major (gain first's n joints, then first+1 …);
                    a set larger than one frame is sent in parts (:func:`set_gains_parts`)
  ENABLE      0x03  —
  DISABLE     0x04  —
  HEARTBEAT   0x05  —
  HELLO       0x06  u8 protocol version of the host
  CLEAR_FAULT 0x07  —
  TEST_MODE   0x08  u8 mode (TEST_*), u16 duration ms, u16 argument — optional (a
                    device advertises it in INFO's supported bits); accepted with the
                    motors off only; the device misbehaves on purpose for the
                    conformance suite (docs/protocol.md, "Test mode")
  SET_TARGET  0x09  u32 t_us (device time the target is at), u8 kind (TARGET_POINT:
                    x, y, z m in the base frame, vx, vy, vz m/s; TARGET_DIRECTION:
                    a direction of any non-zero length and its rate, 1/s), f4 x, y, z,
                    f4 vx, vy, vz — optional (INFO's supported bit 9): the device
                    solves the IK itself (docs/protocol.md, "On-board IK")
device → host
  TELEMETRY   0x81  u32 boot id, u32 t_us device time, u16 flags (FLAG_*), u8 latched
                    fault code (0: none), u8 n, u16 last SET_POINT sequence applied,
                    u16 last ENABLE/DISABLE/CLEAR_FAULT/SET_GAINS sequence applied,
                    i4[n] encoder counts, f4[n] joint rate rad/s, f4[n] commanded
                    voltage V, f4[n] motor current A
  ACK         0x82  u8 message id, u16 sequence acknowledged
  NACK        0x83  u8 message id, u16 sequence, u8 reason (NACK_*)
  FAULT       0x84  u8 code (FAULT_*), u16 flags, u32 t_us
  INFO        0x85  u8 protocol version, u8 n, u32 boot id, u32 t_us, u16 control
                    rate Hz, u16 watchdog hold ms, u16 watchdog disable ms, u32
                    supported host message ids (bit k: id k), u8 controllers
                    (bit CONTROLLER_*), f4 clock scale (device s per real s; 1 on
                    hardware), 8 s firmware id (ASCII, NUL padded), f4[n] encoder
                    counts per rev, f4[n] reduction (encoder shaft : load), f4[n]
                    lower limit rad, f4[n] upper limit rad
"""
from __future__ import annotations

import binascii
import re
import struct
from typing import NamedTuple

import numpy as np

from .. import GimbalJaxError
from .timing import INTER_BYTE_TIMEOUT_S

__all__ = ["ACK", "CLEAR_FAULT", "CONTROLLER_CASCADED_PI", "CONTROLLER_STABILISED",
           "DISABLE", "ENABLE", "FAULT", "FAULT_NAMES", "Frame", "FrameDecoder", "GAIN_NAMES",
           "GAIN_SETS", "HEADER_SIZE", "HEARTBEAT", "HELLO", "INFO", "LAYOUTS", "Layout",
           "MAX_FRAME", "MAX_JOINTS", "MAX_PAYLOAD", "MESSAGE_NAMES", "NACK", "NACK_NAMES",
           "PROTOCOL_VERSION", "ProtocolError", "SET_GAINS", "SET_POINT", "START",
           "SET_TARGET", "SeqTracker", "TARGET_DIRECTION", "TARGET_KINDS", "TARGET_POINT",
           "TELEMETRY", "TEST_MODE", "TEST_MODE_NAMES", "crc8", "crc16", "decode_payload",
           "encode", "encode_frame", "renumber", "set_gains_parts", "set_target",
           "setpoint_reference",
           "telemetry_args", "telemetry_frame"]

START = b"\xA5\x5A"
PROTOCOL_VERSION = 2
MAX_PAYLOAD = 128
HEADER_SIZE = 8
MAX_FRAME = HEADER_SIZE + MAX_PAYLOAD + 2

SET_POINT, SET_GAINS, ENABLE, DISABLE, HEARTBEAT, HELLO, CLEAR_FAULT, TEST_MODE, SET_TARGET = (
    range(1, 10))
TELEMETRY, ACK, NACK, FAULT, INFO = 0x81, 0x82, 0x83, 0x84, 0x85

#: telemetry status flags (the device's state, sent in every frame)
FLAG_ENABLED, FLAG_HOLD, FLAG_AT_LIMIT, FLAG_SATURATED, FLAG_GYRO, FLAG_FAULT, FLAG_OVERRUN = (
    1, 2, 4, 8, 16, 32, 64)
#: fault codes (FAULT frames; the latched code is also in every telemetry frame)
FAULT_WATCHDOG, FAULT_ENCODER, FAULT_HOST_SILENT = 1, 2, 4
FAULT_NAMES = {FAULT_WATCHDOG: "watchdog hold (no heartbeat)", FAULT_ENCODER: "encoder stuck",
               FAULT_HOST_SILENT: "watchdog disable (host silent)"}
#: NACK reasons
(NACK_BAD_PAYLOAD, NACK_NOT_FINITE, NACK_UNKNOWN, NACK_FAULTED, NACK_STALE, NACK_NOT_ENABLED,
 NACK_UNSUPPORTED, NACK_STATE, NACK_NOT_SOLVED) = range(1, 10)
NACK_NAMES = {NACK_BAD_PAYLOAD: "bad payload", NACK_NOT_FINITE: "not finite",
              NACK_UNKNOWN: "unknown message", NACK_FAULTED: "fault latched",
              NACK_STALE: "setpoint time outside the extrapolation window",
              NACK_NOT_ENABLED: "not enabled",
              NACK_UNSUPPORTED: "unsupported controller or test mode",
              NACK_STATE: "not accepted in this state (TEST_MODE: motors must be off)",
              NACK_NOT_SOLVED: "on-board IK did not solve the target (nothing applied)"}
#: SET_TARGET kinds (optional on-board IK, docs/protocol.md "On-board IK"): a point (m,
#: base frame) or a direction (base frame, any non-zero length; the device solves the
#: point DIRECTION_M along it)
TARGET_POINT, TARGET_DIRECTION = 0, 1
TARGET_KINDS = {TARGET_POINT: "point", TARGET_DIRECTION: "direction"}
#: m: how far along a TARGET_DIRECTION the device puts the point it solves (the parallax
#: of a camera offset of 0.1 m is then 1e-7 rad; firmware/solver/README.md)
DIRECTION_M = 1e6
#: TEST_MODE modes (optional; the conformance suite's requests, docs/protocol.md):
#: what the device does on purpose for ``duration`` ms (0: until TEST_NONE)
(TEST_NONE, TEST_RESET, TEST_RESET_REENUMERATE, TEST_FREEZE_CLOCK, TEST_NAN_TELEMETRY,
 TEST_REPEAT_TELEMETRY, TEST_REPLAY) = range(7)
TEST_MODE_NAMES = {
    TEST_NONE: "end every test mode now",
    TEST_RESET: "reset now as at power-up (new boot id, clock 0), the port kept",
    TEST_RESET_REENUMERATE: "reset now; the USB port vanishes for `duration` ms and "
                            "re-enumerates",
    TEST_FREEZE_CLOCK: "the time field of TELEMETRY and INFO stops advancing for `duration` "
                       "ms",
    TEST_NAN_TELEMETRY: "the TELEMETRY current field is NaN for `duration` ms",
    TEST_REPEAT_TELEMETRY: "every TELEMETRY frame is sent `argument` times (same bytes) for "
                           "`duration` ms: a flood of `argument` × the telemetry rate",
    TEST_REPLAY: "one TELEMETRY frame sent `argument` ms earlier is sent again, once"}

#: controllers of SET_GAINS and their gains, in index order (units:
#: components/controller.py ``Gains`` and components/stabilised.py ``StabGains``)
CONTROLLER_CASCADED_PI, CONTROLLER_STABILISED = 0, 1
GAIN_NAMES = ("kp_pos", "ki_pos", "kp_vel", "ki_vel", "k_ff", "k_emf", "vel_filter_hz",
              "omega_max", "v_max")
GAIN_SETS = {CONTROLLER_CASCADED_PI: GAIN_NAMES,
             CONTROLLER_STABILISED: ("kp_pos", "ki_pos", "k_ff", "kp_rate", "ki_rate", "k_acc",
                                     "dob_hz", "k_grav", "k_fric", "inertia_n", "coulomb_n",
                                     "viscous_n", "fric_width", "ref_hz", "accel_max",
                                     "omega_max", "v_max")}


class ProtocolError(GimbalJaxError, ValueError):
    """A payload that does not match its message id's layout."""


class Frame(NamedTuple):
    msg_id: int
    seq: int
    payload: bytes


class Layout(NamedTuple):
    """One message's payload: a fixed little-endian struct, then arrays.

    ``arrays`` are (name, dtype, length) with length ``"n"`` (per joint) or
    ``"count*n"`` (SET_GAINS' values); ``sender`` is "host" or "device"."""

    name: str
    sender: str
    fixed: str
    fields: tuple
    arrays: tuple = ()


LAYOUTS = {
    SET_POINT: Layout("SET_POINT", "host", "<IB", ("t_us", "n"),
                      (("q", "<f4", "n"), ("qd", "<f4", "n"))),
    SET_GAINS: Layout("SET_GAINS", "host", "<BBBBB",
                      ("controller", "first", "count", "n", "last"),
                      (("values", "<f4", "count*n"),)),
    ENABLE: Layout("ENABLE", "host", "<", ()),
    DISABLE: Layout("DISABLE", "host", "<", ()),
    HEARTBEAT: Layout("HEARTBEAT", "host", "<", ()),
    HELLO: Layout("HELLO", "host", "<B", ("version",)),
    CLEAR_FAULT: Layout("CLEAR_FAULT", "host", "<", ()),
    TEST_MODE: Layout("TEST_MODE", "host", "<BHH", ("mode", "duration_ms", "argument")),
    SET_TARGET: Layout("SET_TARGET", "host", "<IBffffff",
                       ("t_us", "kind", "x", "y", "z", "vx", "vy", "vz")),
    TELEMETRY: Layout("TELEMETRY", "device", "<IIHBBHH",
                      ("boot_id", "t_us", "flags", "fault", "n", "sp_seq", "cmd_seq"),
                      (("counts", "<i4", "n"), ("gyro", "<f4", "n"), ("voltage", "<f4", "n"),
                       ("current", "<f4", "n"))),
    ACK: Layout("ACK", "device", "<BH", ("msg_id", "seq")),
    NACK: Layout("NACK", "device", "<BHB", ("msg_id", "seq", "reason")),
    FAULT: Layout("FAULT", "device", "<BHI", ("code", "flags", "t_us")),
    INFO: Layout("INFO", "device", "<BBIIHHHIBf8s",
                 ("version", "n", "boot_id", "t_us", "control_rate_hz", "watchdog_hold_ms",
                  "watchdog_disable_ms", "supported", "controllers", "clock_scale",
                  "firmware_id"),
                 (("counts_per_rev", "<f4", "n"), ("reduction", "<f4", "n"),
                  ("limit_lo", "<f4", "n"), ("limit_hi", "<f4", "n"))),
}
MESSAGE_NAMES = {k: v.name for k, v in LAYOUTS.items()}
_STRUCTS = {k: struct.Struct(v.fixed) for k, v in LAYOUTS.items()}
#: per message, each fixed field's struct code ("I", "H", "8s", …)
_CODES = {k: tuple(re.findall(r"\d*[a-zA-Z?]", v.fixed[1:])) for k, v in LAYOUTS.items()}


def _max_joints():
    """The largest n every message with per-joint arrays fits in one frame."""
    out = 255
    for mid, lay in LAYOUTS.items():
        per = sum(np.dtype(d).itemsize for _, d, ln in lay.arrays if ln == "n")
        if per:
            out = min(out, (MAX_PAYLOAD - _STRUCTS[mid].size) // per)
    return out


#: joints a device may have (INFO, the longest per-joint message, sets it: 5)
MAX_JOINTS = _max_joints()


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


def encode_frame(msg_id: int, seq: int, payload: bytes = b"",
                 version: int = PROTOCOL_VERSION) -> bytes:
    """One frame's bytes (see the module docstring).  ``version`` other than
    PROTOCOL_VERSION only to play a foreign device in tests."""
    if len(payload) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    head = _HDR.pack(version & 0xFF, len(payload), msg_id & 0xFF, seq & 0xFFFF)
    body = head + bytes((crc8(head),)) + payload
    return START + body + struct.pack("<H", crc16(body))


def _array_len(length, fields):
    return fields["count"] * fields["n"] if length == "count*n" else fields["n"]


def encode(msg_id: int, seq: int, **fields) -> bytes:
    """The frame of message ``msg_id`` from its fields (names of :data:`LAYOUTS`);
    ``n`` is taken from the first per-joint array when not given."""
    lay = LAYOUTS[msg_id]
    if "n" in lay.fields and "n" not in fields:
        fields["n"] = len(fields[lay.arrays[0][0]]) if lay.arrays[0][2] == "n" else 0
    vals = []
    for name, code in zip(lay.fields, _CODES[msg_id]):
        v = fields[name]
        if code == "I":
            v = int(v) & 0xFFFFFFFF
        elif code == "H":
            v = int(v) & 0xFFFF
        elif code.endswith("s"):
            v = v.encode("ascii") if isinstance(v, str) else bytes(v)
        vals.append(v)
    out = _STRUCTS[msg_id].pack(*vals)
    for name, dtype, length in lay.arrays:
        a = np.asarray(fields[name], dtype=dtype).reshape(-1)
        want = _array_len(length, fields)
        if a.shape[0] != want:
            raise ProtocolError(f"{lay.name}.{name}: expected {want} values, got {a.shape[0]}")
        out += a.tobytes()
    return encode_frame(msg_id, seq, out)


def set_point(seq: int, t_us: int, q, qd) -> bytes:
    return encode(SET_POINT, seq, t_us=t_us, q=q, qd=qd)


def set_target(seq: int, t_us: int, target, rate=(0.0, 0.0, 0.0),
               kind: int = TARGET_POINT) -> bytes:
    """SET_TARGET: ``target`` (3,) (m, base frame, or a direction) at device time ``t_us``,
    moving at ``rate`` (3,) (m/s, or the direction's rate, 1/s)."""
    x, y, z = (float(a) for a in np.asarray(target, float).reshape(3))
    vx, vy, vz = (float(a) for a in np.asarray(rate, float).reshape(3))
    return encode(SET_TARGET, seq, t_us=t_us, kind=kind, x=x, y=y, z=z, vx=vx, vy=vy, vz=vz)


def set_gains_parts(seq: int, gains: dict, controller: int = CONTROLLER_CASCADED_PI) -> list:
    """SET_GAINS frames (sequences seq, seq+1, …) carrying ``gains`` (name → (n,)
    values, every gain of the controller's set), as many gains per frame as fit; the
    last part has ``last`` = 1 (the device applies the set then)."""
    names = GAIN_SETS[controller]
    rows = [np.asarray(gains[k], "<f4").reshape(-1) for k in names]
    n = rows[0].shape[0]
    per = max(1, (MAX_PAYLOAD - _STRUCTS[SET_GAINS].size) // (4 * n))
    out = []
    for first in range(0, len(names), per):
        part = rows[first:first + per]
        out.append(encode(SET_GAINS, seq + len(out), controller=controller, first=first,
                          count=len(part), n=n, last=int(first + per >= len(names)),
                          values=np.concatenate(part)))
    return out


def set_gains(seq: int, gains: dict) -> bytes:
    """The cascaded PI's gains in one frame (n ≤ 3); :func:`set_gains_parts` in general."""
    (frame,) = set_gains_parts(seq, gains)
    return frame


def command(msg_id: int, seq: int) -> bytes:
    """ENABLE, DISABLE, HEARTBEAT or CLEAR_FAULT (empty payload)."""
    return encode_frame(msg_id, seq, b"")


def hello(seq: int, version: int = PROTOCOL_VERSION) -> bytes:
    return encode(HELLO, seq, version=version)


def telemetry(seq: int, boot_id: int, t_us: int, flags: int, fault: int, sp_seq: int,
              cmd_seq: int, counts, gyro, voltage, current) -> bytes:
    """TELEMETRY, the 1 kHz frame: the bytes :func:`encode` makes, packed directly."""
    n = len(counts)
    if not (len(gyro) == len(voltage) == len(current) == n):
        raise ProtocolError("TELEMETRY: arrays of different lengths")
    head = _STRUCTS[TELEMETRY].pack(boot_id & 0xFFFFFFFF, t_us & 0xFFFFFFFF, flags & 0xFFFF,
                                    fault, n, sp_seq & 0xFFFF, cmd_seq & 0xFFFF)
    return encode_frame(TELEMETRY, seq, head + np.asarray(counts, "<i4").tobytes()
                        + np.concatenate([np.asarray(gyro, "<f4"), np.asarray(voltage, "<f4"),
                                          np.asarray(current, "<f4")]).tobytes())


def setpoint_reference(q_sp, qd_sp, age_s: float, horizon_s: float):
    """(q_ref, q̇ feed-forward) a device follows ``age_s`` s after a SET_POINT's time
    (negative: before it): q + q̇·age up to ``horizon_s`` (EXTRAPOLATE_S) past it, then held
    at q + q̇·horizon with no feed-forward (docs/protocol.md, SET_POINT; the C core's
    ``extrapolate``, firmware/core/gjx_control.cpp, tested equal)."""
    if age_s > horizon_s:
        return q_sp + qd_sp * horizon_s, np.zeros(np.shape(qd_sp))
    return q_sp + qd_sp * age_s, qd_sp


def renumber(seq: int, frame: bytes) -> bytes:
    """A whole frame's bytes (encoded elsewhere: the firmware core's) with sequence number
    ``seq``: the frame itself when it has that number already, else re-encoded."""
    if frame[5] | frame[6] << 8 == seq & 0xFFFF:
        return frame
    return encode_frame(frame[4], seq, frame[HEADER_SIZE:-2], frame[2])


def telemetry_frame(seq: int, frame: bytes) -> bytes:
    """A TELEMETRY frame encoded elsewhere, numbered ``seq`` (:func:`renumber`): a device
    transport passes it on as :func:`telemetry`'s bytes (hil/transport.py)."""
    return renumber(seq, frame)


def telemetry_args(frame: bytes) -> tuple:
    """A whole TELEMETRY frame's fields as :func:`telemetry`'s arguments after ``seq``
    (re-encoding them gives the frame's payload back)."""
    m = decode_payload(Frame(frame[4], frame[5] | frame[6] << 8, bytes(frame[HEADER_SIZE:-2])))
    return (m["boot_id"], m["t_us"], m["flags"], m["fault"], m["sp_seq"], m["cmd_seq"],
            m["counts"], m["gyro"], m["voltage"], m["current"])


def test_mode(seq: int, mode: int, duration_ms: int = 0, argument: int = 0) -> bytes:
    return encode(TEST_MODE, seq, mode=mode, duration_ms=duration_ms, argument=argument)


def ack(seq: int, msg_id: int, acked_seq: int) -> bytes:
    return encode_frame(ACK, seq, _STRUCTS[ACK].pack(msg_id, acked_seq & 0xFFFF))


def nack(seq: int, msg_id: int, acked_seq: int, reason: int) -> bytes:
    return encode_frame(NACK, seq, _STRUCTS[NACK].pack(msg_id, acked_seq & 0xFFFF, reason))


def fault(seq: int, code: int, flags: int, t_us: int) -> bytes:
    return encode(FAULT, seq, code=code, flags=flags, t_us=t_us)


def info(seq: int, fields: dict) -> bytes:
    """INFO from its fields (a dict: the device hands them over as one argument)."""
    return encode(INFO, seq, **fields)


# --------------------------------------------------------------------------- payloads

_BOOT_ID = struct.Struct("<I")


def telemetry_boot_id(frame: Frame):
    """A TELEMETRY frame's boot id (its first 4 payload bytes) without decoding the
    rest; None if the payload is too short."""
    p = frame.payload
    return _BOOT_ID.unpack_from(p)[0] if len(p) >= 4 else None


def decode_payload(frame: Frame) -> dict:
    """The fields of a frame's payload as a dict (arrays as float64 / int64 NumPy;
    ``firmware_id`` as str); :class:`ProtocolError` if the payload does not match the
    layout of its message id."""
    mid, p = frame.msg_id, frame.payload
    if mid == TELEMETRY:
        return _decode_telemetry(p)
    return _decode_layout(mid, p)


#: TELEMETRY's fixed head, then n int32 counts and 3n float32 (gyro, voltage, current)
_TEL_HEAD = _STRUCTS[TELEMETRY]
_TEL_FIELDS = LAYOUTS[TELEMETRY].fields
_TEL_N = _TEL_FIELDS.index("n")


def _decode_telemetry(p: bytes) -> dict:
    """:func:`_decode_layout` for TELEMETRY, the 1-4 kHz frame, in three calls (the same
    dict, types and errors: tests/test_protocol.py compares the two)."""
    try:
        head = _TEL_HEAD.unpack_from(p)
    except struct.error:
        return _decode_layout(TELEMETRY, p)             # its error message
    n, off = head[_TEL_N], _TEL_HEAD.size
    if len(p) != off + 16 * n:
        return _decode_layout(TELEMETRY, p)
    out = dict(zip(_TEL_FIELDS, head))
    out["counts"] = np.frombuffer(p, "<i4", n, off).astype(np.int64)
    f = np.frombuffer(p, "<f4", 3 * n, off + 4 * n).astype(np.float64)
    out["gyro"], out["voltage"], out["current"] = f[:n], f[n:2 * n], f[2 * n:]
    return out


def _decode_layout(mid: int, p: bytes) -> dict:
    """:func:`decode_payload` by the message's :data:`LAYOUTS` entry."""
    lay = LAYOUTS.get(mid)
    if lay is None:
        raise ProtocolError(f"unknown message id 0x{mid:02x}")
    st = _STRUCTS[mid]
    try:
        out = dict(zip(lay.fields, st.unpack_from(p)))
        off = st.size
        need = off + sum(np.dtype(d).itemsize * _array_len(ln, out) for _, d, ln in lay.arrays)
        if len(p) != need:
            raise ProtocolError(f"{lay.name}: payload of {len(p)} bytes, expected {need}")
        for name, dtype, length in lay.arrays:
            k = _array_len(length, out)
            a = np.frombuffer(p, dtype=dtype, count=k, offset=off)
            out[name] = a.astype(np.float64 if dtype == "<f4" else np.int64)
            off += a.nbytes
    except struct.error as e:
        raise ProtocolError(f"{lay.name}: bad payload ({e})") from None
    if "firmware_id" in out:
        out["firmware_id"] = out["firmware_id"].rstrip(b"\0").decode("ascii", "replace")
    return out


# --------------------------------------------------------------------------- decode

class FrameDecoder:
    """Incremental receiver: ``feed(bytes, now) -> [Frame]``; never raises on any input.

    Counters: ``frames`` decoded, ``crc_errors`` (header check or CRC-16 failed),
    ``header_errors`` (header check failed), ``bad_headers`` (header check held but the
    version or length is out of range; ``foreign_version`` is the last such version),
    ``resyncs`` (times bytes were skipped to reach a start marker), ``garbage_bytes``
    (bytes skipped), ``timeouts`` (partial frames dropped by :meth:`expire`)."""

    def __init__(self, version: int = PROTOCOL_VERSION,
                 timeout_s: float = INTER_BYTE_TIMEOUT_S):
        self.version = version
        self.timeout_s = timeout_s
        self.buf = bytearray()
        self.last_byte = None
        self.frames = 0
        self.crc_errors = 0
        self.header_errors = 0
        self.bad_headers = 0
        self.foreign_version = None
        self.resyncs = 0
        self.garbage_bytes = 0
        self.timeouts = 0

    def stats(self) -> dict:
        return {"frames": self.frames, "crc_errors": self.crc_errors,
                "header_errors": self.header_errors, "bad_headers": self.bad_headers,
                "resyncs": self.resyncs, "garbage_bytes": self.garbage_bytes,
                "timeouts": self.timeouts}

    def _skip(self, k):
        del self.buf[:k]
        self.garbage_bytes += k

    def feed(self, data: bytes, now: float | None = None) -> list[Frame]:
        """Frames completed by ``data``; ``now`` (s, any clock :meth:`expire` is given)
        stamps the arrival for the inter-byte timeout."""
        if now is not None and data:
            self.last_byte = now
        self.buf += data
        return self._scan(final=False)

    def expire(self, now: float) -> list[Frame]:
        """After ``timeout_s`` without a byte, whatever is buffered can no longer be
        completed: drop the partial frame at its head and decode what follows it
        (a complete DISABLE behind a truncated SET_POINT comes out now)."""
        if not self.buf or self.last_byte is None or now - self.last_byte < self.timeout_s:
            return []
        self.timeouts += 1
        return self._scan(final=True)

    def _scan(self, final: bool) -> list[Frame]:
        buf = self.buf
        out = []
        while True:
            i = buf.find(START)
            if i < 0:
                # keep a trailing first marker byte (unless final); the rest is garbage
                keep = 1 if buf[-1:] == START[:1] and not final else 0
                if len(buf) - keep:
                    self.resyncs += 1
                    self._skip(len(buf) - keep)
                return out
            if i:
                self.resyncs += 1
                self._skip(i)
            if len(buf) < HEADER_SIZE:
                if final:
                    self._skip(1)
                    continue
                return out
            ver, length, mid, seq = _HDR.unpack_from(buf, 2)
            if crc8(bytes(buf[2:7])) != buf[7]:
                self.crc_errors += 1
                self.header_errors += 1
                self._skip(1)
                continue
            if ver != self.version or length > MAX_PAYLOAD:
                self.bad_headers += 1
                if ver != self.version:
                    self.foreign_version = ver
                self._skip(1)
                continue
            end = HEADER_SIZE + length + 2
            if len(buf) < end:
                if final:   # truncated: its sender went quiet
                    self._skip(1)
                    continue
                return out
            body = bytes(buf[2:end - 2])
            if crc16(body) != buf[end - 2] | (buf[end - 1] << 8):
                self.crc_errors += 1
                self._skip(1)
                continue
            out.append(Frame(mid, seq, body[6:]))
            self.frames += 1
            del buf[:end]


#: how far back (frames) a receiver still takes a frame it has not seen as late, not as
#: a replay: twice the device's telemetry send buffer (32 frames, hil/timing.py), the
#: most a control frame sent ahead of queued telemetry can overtake
SEQ_WINDOW = 64


class SeqTracker:
    """Sequence tracking for one sender, with a sliding window of recently seen numbers
    (the anti-replay window of DTLS/IPsec, RFC 6347 §4.1.2.6, in our own form).

    Sequence order is not wire order: a device sends its control frames (ACK, NACK,
    FAULT, INFO) ahead of telemetry already queued, so a telemetry frame may arrive
    after a control frame numbered later.  ``update(seq)`` returns the number of frames
    missing before ``seq`` (0 for a frame newer by one, and for a late frame: an older
    number inside the last :data:`SEQ_WINDOW` not seen yet, counted in ``late`` and
    taken off ``missing``), or −1 for a frame to drop: a repeat of the last
    (``duplicates``), or an older number seen before or outside the window (``replayed``).  Neither
    moves ``last``.  ``gaps`` counts gap events, ``missing`` frames."""

    def __init__(self):
        self.last = None
        self.gaps = 0
        self.missing = 0
        self.duplicates = 0
        self.replayed = 0
        self.late = 0
        self.was_late = False     # whether the last update took a late frame
        self.epoch = 0
        self._seen = set()        # the numbers seen among the last SEQ_WINDOW

    def reset(self):
        self.last = None
        self._seen = set()

    def _classify(self, seq: int) -> str:
        if self.last is None:
            return "first"
        d = (seq - self.last) & 0xFFFF
        if d == 0:
            return "duplicate"
        if d > 0x8000:
            if seq in self._seen or 0x10000 - d > SEQ_WINDOW:
                return "replayed"
            return "late"
        return "newer"

    def update(self, seq: int) -> int:
        kind = self._classify(seq)
        self.was_late = kind == "late"
        if kind == "duplicate":
            self.duplicates += 1
            return -1
        if kind == "replayed":
            self.replayed += 1
            return -1
        self._seen.add(seq)
        if kind == "late":
            self.late += 1
            self.missing = max(self.missing - 1, 0)
            return 0
        if kind == "first":
            self.last = seq
            return 0
        d = (seq - self.last) & 0xFFFF
        if seq < self.last:
            self.epoch += 1
        self.last = seq
        self._seen.discard((seq - SEQ_WINDOW) & 0xFFFF)
        if len(self._seen) > 2 * SEQ_WINDOW:    # after a jump: keep only the window
            self._seen = {q for q in self._seen if (seq - q) & 0xFFFF <= SEQ_WINDOW}
        if d > 1:
            self.gaps += 1
            self.missing += d - 1
        return d - 1

    def is_old(self, seq: int) -> bool:
        """True (and counted, as :meth:`update` would) for a frame :meth:`update` would
        drop; ``last`` is not moved either way (the receive path's fast check)."""
        kind = self._classify(seq)
        if kind == "duplicate":
            self.duplicates += 1
            return True
        if kind == "replayed":
            self.replayed += 1
            return True
        return False

    def unwrapped(self, seq: int) -> int:
        """seq + 65536 × wraps seen (after :meth:`update`)."""
        return self.epoch * 0x10000 + seq
