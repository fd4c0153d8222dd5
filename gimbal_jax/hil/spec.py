"""The protocol specification and its golden vectors, generated from the codec (no JAX).

``docs/protocol.md`` is :data:`TEMPLATE` (hand-written prose, package data beside
this module) with every ``<!-- gen:NAME -->`` line replaced by a table made from
:mod:`protocol` (``LAYOUTS``, flags, faults, NACK reasons, test modes, gain sets),
:mod:`timing` (every constant and its rationale comment) and :func:`golden_vectors`
(frames made by the codec).  ``gimbal-jax hil-spec`` writes both files;
``tests/test_spec.py`` regenerates them and compares with the committed ones.
"""
from __future__ import annotations

import json
import math
import pathlib
import re
import struct

import numpy as np

from . import protocol as pr
from . import timing as T

__all__ = ["GOLDEN", "TEMPLATE", "golden_json", "golden_vectors", "encode_fields", "render", "vector_fields"]

HERE = pathlib.Path(__file__).resolve().parent
TEMPLATE = HERE / "protocol_template.md"
GOLDEN = HERE / "golden_vectors.json"

#: every flag, fault, NACK reason: when the device produces it (tests check none is missing)
WHEN = {
    "FLAG_ENABLED": "state ENABLED or HOLD (motors energised)",
    "FLAG_HOLD": "state HOLD: no HEARTBEAT for the watchdog hold time; the measured position "
                 "at that moment is held, setpoints are refused",
    "FLAG_AT_LIMIT": "this period's reference was clamped to a joint limit, or a voltage "
                     "driving a joint further past its limit was cut",
    "FLAG_SATURATED": "some joint's commanded voltage is at v_max this period",
    "FLAG_GYRO": "the joint-rate field is measured (a gyro or the encoder's derivative); "
                 "clear: the field is 0 and means nothing",
    "FLAG_FAULT": "a fault code is latched (the byte `fault` is non-zero)",
    "FLAG_OVERRUN": "control periods were missed since the last frame (the clock skipped)",
    "FAULT_WATCHDOG": "ENABLED and no HEARTBEAT (nor ENABLE) for watchdog_hold_ms: → HOLD; "
                      "sent once as a FAULT frame, not latched (HOLD is in the flags)",
    "FAULT_ENCODER": "ENABLED, a joint's counts unchanged for ENCODER_STALL_S while its "
                     "voltage magnitude ≥ ½ v_max: motors off, latched → FAULTED",
    "FAULT_HOST_SILENT": "no HEARTBEAT for watchdog_disable_ms (HOLD included): motors off, "
                         "latched → FAULTED",
    "NACK_BAD_PAYLOAD": "payload length or shape does not match the layout (n ≠ the "
                        "device's joints, gains out of range, a SET_GAINS part missing; "
                        "a SET_TARGET kind other than 0 or 1, or a target vector of zero "
                        "length)",
    "NACK_NOT_FINITE": "a float field is NaN or ±inf (nothing of the frame is applied)",
    "NACK_UNKNOWN": "message id the device does not implement",
    "NACK_FAULTED": "ENABLE while a fault is latched (CLEAR_FAULT first)",
    "NACK_STALE": "SET_POINT (or SET_TARGET) whose t_us is further than EXTRAPOLATE_S "
                  "from the device's now",
    "NACK_NOT_ENABLED": "SET_POINT (or SET_TARGET) while not ENABLED (OFF, HOLD, FAULTED)",
    "NACK_UNSUPPORTED": "SET_GAINS for a controller the firmware lacks; a TEST_MODE mode "
                        "it does not play",
    "NACK_STATE": "TEST_MODE while the motors are on (ENABLED, HOLD) or FAULTED",
    "NACK_NOT_SOLVED": "SET_TARGET whose on-board solve ended with a status other than OK, "
                       "CLAMPED or SINGULAR (not converged, unreachable): nothing applied, "
                       "the previous setpoint goes on (extrapolated, then held)",
}

#: per field: unit and meaning (the tables' last column)
FIELDS = {
    "t_us": "µs, device clock (u32, wraps after 71.6 min)", "n": "joints",
    "q": "rad, load angle, joint frame", "qd": "rad/s, rate feed-forward",
    "controller": "CONTROLLER_* (0 cascaded PI, 1 stabilised)",
    "first": "index of the first gain in this part", "count": "gains in this part",
    "last": "1: this part completes the set (apply it atomically)",
    "values": "gain-major: gain `first`'s n joints, then `first`+1 …",
    "version": "protocol version", "mode": "TEST_* (below)",
    "duration_ms": "ms the mode lasts (0: until TEST_NONE)", "argument": "mode's argument",
    "boot_id": "random, new at every power-up / reset, never 0",
    "flags": "FLAG_* bits (below)", "fault": "latched fault code (0: none)",
    "sp_seq": "sequence of the last SET_POINT (or SET_TARGET) applied (0 after boot)",
    "kind": "TARGET_POINT 0 (m, base frame) or TARGET_DIRECTION 1 (base frame, any length)",
    "x": "target x: m (point) or direction", "y": "target y", "z": "target z",
    "vx": "target rate x: m/s (point) or 1/s (direction)", "vy": "target rate y",
    "vz": "target rate z",
    "cmd_seq": "sequence of the last ENABLE/DISABLE/CLEAR_FAULT/SET_GAINS applied",
    "counts": "encoder counts since the encoder's zero (int32)",
    "gyro": "rad/s, joint rate (valid when FLAG_GYRO)", "voltage": "V, commanded motor voltage",
    "current": "A, motor current", "msg_id": "message id answered", "seq": "its sequence",
    "reason": "NACK_* (below)", "code": "FAULT_* (below)",
    "control_rate_hz": "Hz, control loop and telemetry rate",
    "watchdog_hold_ms": "ms, no heartbeat → HOLD", "watchdog_disable_ms": "ms, → motors off",
    "supported": "bit k set: host message id k implemented",
    "controllers": "bit k set: CONTROLLER k accepted by SET_GAINS",
    "clock_scale": "device s per real s (1 on hardware; 0: simulated clock)",
    "firmware_id": "ASCII, NUL padded", "counts_per_rev": "encoder counts per revolution",
    "reduction": "encoder shaft turns per load turn (1: encoder on the load)",
    "limit_lo": "rad, lower joint limit", "limit_hi": "rad, upper joint limit",
}

_TYPES = {"B": "u8", "H": "u16", "I": "u32", "f": "f32", "8s": "char[8]", "<i4": "i32",
          "<f4": "f32"}


def _f32(x):
    return float(np.float32(x))


def golden_vectors() -> list:
    """Frames both ways, every message, edge values — as (name, msg id, seq, fields)."""
    n5 = pr.MAX_JOINTS
    info = dict(version=pr.PROTOCOL_VERSION, boot_id=0x1A2B3C4D, t_us=1500,
                control_rate_hz=1000, watchdog_hold_ms=int(T.WATCHDOG_HOLD_S * 1e3),
                watchdog_disable_ms=int(T.WATCHDOG_DISABLE_S * 1e3),
                supported=0x1FE, controllers=1, clock_scale=1.0, firmware_id="gjx-virt",
                counts_per_rev=[16384.0, 16384.0], reduction=[14.0, 14.0],
                limit_lo=[-3.125, -1.5], limit_hi=[3.125, 1.5])
    tel = dict(boot_id=0x1A2B3C4D, t_us=20000, flags=pr.FLAG_ENABLED | pr.FLAG_GYRO, fault=0,
               sp_seq=2, cmd_seq=1, counts=[1234, -567], gyro=[0.5, -0.125],
               voltage=[1.5, -2.25], current=[0.0625, -0.03125])
    cpi = {k: [float(i + 1), float(i) + 0.5] for i, k in enumerate(pr.GAIN_NAMES)}
    stab = {k: [float(i), float(i) + 0.25, -float(i)]
            for i, k in enumerate(pr.GAIN_SETS[pr.CONTROLLER_STABILISED])}
    v = [
        ("SET_POINT, two joints", pr.SET_POINT, 2,
         dict(t_us=20000, q=[0.5, -0.25], qd=[1.0, 0.0])),
        ("SET_POINT, MAX_JOINTS joints, negative angles, t_us at the u32 wrap, seq 65535",
         pr.SET_POINT, 0xFFFF, dict(t_us=0xFFFFFFFF, q=[-3.0, -1.5, 0.0, 1.5, 3.0][:n5],
                                    qd=[-0.5, 0.25, 0.0, -0.25, 0.5][:n5])),
        ("SET_POINT with NaN: the device refuses it (NACK_NOT_FINITE), applies nothing",
         pr.SET_POINT, 3, dict(t_us=21000, q=[math.nan, 0.0], qd=[0.0, 0.0])),
        ("ENABLE", pr.ENABLE, 1, {}), ("DISABLE", pr.DISABLE, 4, {}),
        ("HEARTBEAT", pr.HEARTBEAT, 1, {}), ("CLEAR_FAULT", pr.CLEAR_FAULT, 5, {}),
        ("HELLO", pr.HELLO, 0, dict(version=pr.PROTOCOL_VERSION)),
        ("TEST_MODE: telemetry sent 3× for 1 s", pr.TEST_MODE, 6,
         dict(mode=pr.TEST_REPEAT_TELEMETRY, duration_ms=1000, argument=3)),
        ("SET_TARGET, a point 10 m ahead moving sideways at 1 m/s", pr.SET_TARGET, 15,
         dict(t_us=20000, kind=pr.TARGET_POINT, x=10.0, y=-0.5, z=2.0, vx=0.0, vy=1.0,
              vz=0.0)),
        ("SET_TARGET, a direction (any length), t_us at the u32 wrap, seq 65535",
         pr.SET_TARGET, 0xFFFF, dict(t_us=0xFFFFFFFF, kind=pr.TARGET_DIRECTION, x=0.75,
                                     y=0.5, z=-0.25, vx=-0.125, vy=0.0, vz=0.0625)),
        ("SET_TARGET with NaN: the device refuses it (NACK_NOT_FINITE), applies nothing",
         pr.SET_TARGET, 16, dict(t_us=21000, kind=pr.TARGET_POINT, x=math.nan, y=0.0,
                                 z=0.0, vx=0.0, vy=0.0, vz=0.0)),
        ("SET_TARGET, a zero vector: no direction (NACK_BAD_PAYLOAD)", pr.SET_TARGET, 17,
         dict(t_us=21000, kind=pr.TARGET_DIRECTION, x=0.0, y=0.0, z=0.0, vx=0.0, vy=0.0,
              vz=0.0)),
    ]
    for k, f in enumerate(pr.set_gains_parts(7, {k: np.asarray(x) for k, x in cpi.items()})):
        v.append(("SET_GAINS, cascaded PI, 2 joints (one part)", pr.SET_GAINS, 7 + k,
                  _decode(f)))
    parts = pr.set_gains_parts(8, {k: np.asarray(x) for k, x in stab.items()},
                               pr.CONTROLLER_STABILISED)
    for k, f in enumerate(parts):
        v.append((f"SET_GAINS, stabilised, 3 joints, part {k + 1} of {len(parts)}",
                  pr.SET_GAINS, 8 + k, _decode(f)))
    v += [
        ("TELEMETRY, two joints, enabled", pr.TELEMETRY, 10, tel),
        ("TELEMETRY, MAX_JOINTS joints, int32 extremes, u32 wraps, fault latched, seq 65535",
         pr.TELEMETRY, 0xFFFF,
         dict(boot_id=0xFFFFFFFF, t_us=0xFFFFFFFF, flags=pr.FLAG_FAULT | pr.FLAG_OVERRUN,
              fault=pr.FAULT_HOST_SILENT, sp_seq=0xFFFF, cmd_seq=0,
              counts=[-2 ** 31, 2 ** 31 - 1, -1, 0, 1][:n5], gyro=[0.0] * n5,
              voltage=[0.0] * n5, current=[0.0] * n5)),
        ("TELEMETRY with a NaN current: the host stops (a device fault), logs it as null",
         pr.TELEMETRY, 11, dict(tel, t_us=21000, current=[math.nan, 0.0])),
        ("ACK of ENABLE seq 1", pr.ACK, 12, dict(msg_id=pr.ENABLE, seq=1)),
        ("NACK of SET_POINT seq 3: not finite", pr.NACK, 13,
         dict(msg_id=pr.SET_POINT, seq=3, reason=pr.NACK_NOT_FINITE)),
        ("NACK of SET_TARGET seq 15: not solved on board", pr.NACK, 18,
         dict(msg_id=pr.SET_TARGET, seq=15, reason=pr.NACK_NOT_SOLVED)),
        ("FAULT watchdog hold", pr.FAULT, 14,
         dict(code=pr.FAULT_WATCHDOG, flags=pr.FLAG_HOLD, t_us=120000)),
        ("INFO, two joints (the virtual device's shape)", pr.INFO, 0, info),
        ("INFO, MAX_JOINTS joints", pr.INFO, 1,
         dict(info, counts_per_rev=[4096.0] * n5, reduction=[1.0] * n5,
              limit_lo=[-1.0] * n5, limit_hi=[1.0] * n5, clock_scale=0.0)),
        ("INFO, two joints, on-board IK advertised (supported bit 9, SET_TARGET)", pr.INFO, 2,
         dict(info, supported=0x1FE | 1 << pr.SET_TARGET)),
    ]
    return v


def _decode(frame):
    (f,) = pr.FrameDecoder().feed(frame)
    return vector_fields(pr.decode_payload(f))


def vector_fields(msg: dict) -> dict:
    """Decoded fields as the golden file holds them (lists; NaN as the string "NaN")."""
    out = {}
    for k, x in msg.items():
        if isinstance(x, np.ndarray):
            x = [int(a) if x.dtype.kind == "i" else _num(a) for a in x]
        elif isinstance(x, float):
            x = _num(x)
        out[k] = x
    return out


def _num(a):
    a = float(a)
    return a if math.isfinite(a) else ("NaN" if a != a else ("Infinity" if a > 0 else "-Infinity"))


def _unnum(x):
    if isinstance(x, list):
        return [float(a) if isinstance(a, str) else a for a in x]
    return float(x) if x in ("NaN", "Infinity", "-Infinity") else x


def encode_fields(mid, seq, fields) -> bytes:
    """The frame of a golden vector's fields (the codec's builders)."""
    f = {k: _unnum(x) for k, x in fields.items()}
    if mid == pr.ACK:
        return pr.ack(seq, f["msg_id"], f["seq"])
    if mid == pr.NACK:
        return pr.nack(seq, f["msg_id"], f["seq"], f["reason"])
    return pr.encode(mid, seq, **f)


REJECTED = [
    ("CRC-16 wrong (last byte of a HEARTBEAT flipped)", "crc_errors",
     lambda: pr.command(pr.HEARTBEAT, 1)[:-1] + b"\x0D"),
    ("header check wrong (sequence byte changed, CRC-8 not)", "header_errors",
     lambda: pr.command(pr.HEARTBEAT, 1)[:5] + b"\x02" + pr.command(pr.HEARTBEAT, 1)[6:]),
    ("protocol version 1 (another version: rejected, counted, never applied)", "bad_headers",
     lambda: pr.encode_frame(pr.ENABLE, 1, b"", version=1)),
    ("payload length 129 > MAX_PAYLOAD (header check valid)", "bad_headers",
     lambda: _long_header()),
]


def _long_header():
    head = struct.pack("<BBBH", pr.PROTOCOL_VERSION, pr.MAX_PAYLOAD + 1, pr.SET_POINT, 1)
    return pr.START + head + bytes((pr.crc8(head),))


def golden_json() -> str:
    """The golden-vector file's text."""
    frames = []
    for name, mid, seq, fields in golden_vectors():
        lay = pr.LAYOUTS[mid]
        fields = vector_fields(dict(fields)) if fields else {}
        data = encode_fields(mid, seq, fields)
        (f,) = pr.FrameDecoder().feed(data)
        frames.append({"name": name, "message": lay.name, "id": mid,
                       "direction": "host->device" if lay.sender == "host" else "device->host",
                       "seq": seq, "fields": vector_fields(pr.decode_payload(f)),
                       "hex": data.hex()})
    rejected = [{"name": n, "counter": c, "hex": g().hex()} for n, c, g in REJECTED]
    doc = {"format": "gimbal_jax.hil.golden_vectors", "protocol_version": pr.PROTOCOL_VERSION,
           "notes": "Generated by `gimbal-jax hil-spec` from gimbal_jax/hil/protocol.py; "
                    "docs/protocol.md explains every field. Floats are the float32 values "
                    "on the wire; \"NaN\" is a NaN. A receiver must decode each `frames` hex "
                    "to exactly `fields`, and its encoder must produce `hex` from `fields`; "
                    "each `rejected` hex must yield no frame and count under `counter`.",
           "frames": frames, "rejected": rejected}
    return json.dumps(doc, indent=1, ensure_ascii=False) + "\n"


# --------------------------------------------------------------------------- markdown

def _layout_table(mid) -> list:
    lay = pr.LAYOUTS[mid]
    rows, off = [], 0
    for name, code in zip(lay.fields, pr._CODES[mid]):
        size = struct.calcsize("<" + code)
        rows.append(f"| {off} | {size} | {_TYPES[code]} | `{name}` | {FIELDS[name]} |")
        off += size
    per = 0
    for name, dtype, length in lay.arrays:
        sz = np.dtype(dtype).itemsize
        k = "k·n" if length == "count*n" else "n"
        where = f"{off} + {per}n" if per else str(off)
        rows.append(f"| {where} | {sz}{k} | {_TYPES[dtype]}[{k}] | `{name}` | {FIELDS[name]} |")
        per += sz
    if not rows:
        return ["(empty payload)"]
    k = "k·n" if any(ln == "count*n" for _, _, ln in lay.arrays) else "n"
    total = f"{off} + {per}{k}" if per else str(off)
    return ["| offset | bytes | type | field | unit, meaning |", "|---:|---:|---|---|---|",
            *rows, f"| | **{total}** | | | payload length |"]


def _constants(prefix) -> list:
    out = ["| name | value | produced when |", "|---|---:|---|"]
    names = [k for k in vars(pr) if k.startswith(prefix) and isinstance(getattr(pr, k), int)]
    for k in sorted(names, key=lambda k: getattr(pr, k)):
        if True:
            out.append(f"| `{k}` | {getattr(pr, k)} | {WHEN[k]} |")
    return out


def _timing() -> list:
    src = (HERE / "timing.py").read_text(encoding="utf-8").splitlines()
    out = ["| constant | value | rule and rationale |", "|---|---:|---|"]
    doc, prev = [], None
    for line in src:
        if line.startswith("#:"):
            doc.append(line[2:].strip())
        elif re.match(r"[A-Z_]+ = ", line) and (doc or prev):
            name = line.split(" = ")[0]
            v = T.CONSTANTS[name]
            val = f"{v * 1e3:g} ms" if name.endswith("_S") else f"{v:g}"
            text = " ".join(doc).replace("|", "/") if doc else f"(see `{prev}`)"
            out.append(f"| `{name}` | {val} | {text} |")
            doc, prev = [], prev if not doc else name
        else:
            doc, prev = [], None
    missing = set(T.CONSTANTS) - {r.split("`")[1] for r in out[2:]}
    assert not missing, f"timing constants without a rationale comment: {missing}"
    return out


def _vectors() -> list:
    doc = json.loads(golden_json())
    out = []
    for v in doc["frames"]:
        out += [f"- {v['message']} — {v['name']} (seq {v['seq']}):", "",
                "      " + " ".join(v["hex"][i:i + 2].upper() for i in range(0, len(v["hex"]), 2)),
                ""]
    out += ["Rejected (no frame; the counter of `FrameDecoder` that counts it):", ""]
    for v in doc["rejected"]:
        out += [f"- {v['name']} → `{v['counter']}`: `{v['hex'].upper()}`"]
    return out


def _sections() -> dict:
    msgs = []
    for mid, lay in pr.LAYOUTS.items():
        msgs += [f"### 0x{mid:02X} {lay.name} ({lay.sender} → "
                 f"{'device' if lay.sender == 'host' else 'host'})", "", *_layout_table(mid), ""]
    gains = ["| controller | index: gain |", "|---|---|"] + [
        f"| {c} | " + ", ".join(f"{i}: `{g}`" for i, g in enumerate(names)) + " |"
        for c, names in pr.GAIN_SETS.items()]
    tests = ["| mode | value | the device, on request |", "|---|---:|---|"] + [
        f"| `{k}` | {getattr(pr, k)} | {pr.TEST_MODE_NAMES[getattr(pr, k)]} |"
        for k in sorted((k for k in vars(pr) if k.startswith("TEST_") and k not in
                         ("TEST_MODE", "TEST_MODE_NAMES")), key=lambda k: getattr(pr, k))]
    ids = ["| id | message | sender |", "|---|---|---|"] + [
        f"| 0x{m:02X} | {lay.name} | {lay.sender} |" for m, lay in pr.LAYOUTS.items()]
    return {"ids": ids, "messages": msgs, "flags": _constants("FLAG_"),
            "faults": _constants("FAULT_"), "nacks": _constants("NACK_"), "gains": gains,
            "test_modes": tests, "timing": _timing(), "vectors": _vectors(),
            "constants": [f"`PROTOCOL_VERSION` = {pr.PROTOCOL_VERSION}, `MAX_PAYLOAD` = "
                          f"{pr.MAX_PAYLOAD} bytes, `MAX_FRAME` = {pr.MAX_FRAME} bytes, "
                          f"`MAX_JOINTS` = {pr.MAX_JOINTS} (the most joints every per-joint "
                          f"message fits in one frame)."]}


def render() -> str:
    """docs/protocol.md's text: the template with its ``<!-- gen:NAME -->`` lines filled."""
    sec = _sections()
    out = []
    for line in TEMPLATE.read_text(encoding="utf-8").splitlines():
        m = re.fullmatch(r"<!-- gen:(\w+) -->", line.strip())
        out += sec[m.group(1)] if m else [line]
    return "\n".join(out).rstrip("\n") + "\n"
