"""The serial protocol codec (hil.protocol): layout, CRCs, resync, fuzzing."""
from __future__ import annotations

import struct

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from gimbal_jax.hil import protocol as pr


def _crc16_bitwise(data: bytes) -> int:
    c = 0xFFFF
    for b in data:
        c ^= b << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
    return c


def _crc8_bitwise(data: bytes) -> int:
    c = 0
    for b in data:
        c ^= b
        for _ in range(8):
            c = ((c << 1) ^ 0x07) & 0xFF if c & 0x80 else (c << 1) & 0xFF
    return c


def test_crc_check_values():
    assert pr.crc16(b"123456789") == 0x29B1      # CRC-16/CCITT-FALSE check value
    assert pr.crc8(b"123456789") == 0xF4         # CRC-8 (poly 0x07) check value
    data = bytes(range(256)) * 3
    assert pr.crc16(data) == _crc16_bitwise(data)
    assert pr.crc8(data[:40]) == _crc8_bitwise(data[:40])


def test_documented_byte_examples():
    assert pr.command(pr.HEARTBEAT, 1).hex(" ").upper() == "A5 5A 02 00 05 01 00 11 35 0C"
    assert pr.hello(0).hex(" ").upper() == "A5 5A 02 01 06 00 00 AF 02 0A 34"
    sp = pr.set_point(2, 20000, [0.5, -0.25], [1.0, 0.0])
    assert sp.hex(" ").upper() == ("A5 5A 02 15 01 02 00 AC 20 4E 00 00 02 00 00 00 3F 00 00 80 "
                                   "BE 00 00 80 3F 00 00 00 00 41 00")
    assert pr.__doc__.count("11 35 0C") == 1 and "AF 02 0A 34" in pr.__doc__
    assert "41 00" in pr.__doc__


def test_layout_fields():
    f = pr.telemetry(0x1234, 0xC0FFEE01, 123456, pr.FLAG_ENABLED | pr.FLAG_GYRO, 0, 7, 9,
                     [1, -2], [0.1, 0.2], [1.5, -1.5], [0.01, 0.02])
    assert f[:2] == pr.START and f[2] == pr.PROTOCOL_VERSION
    assert f[3] == len(f) - pr.HEADER_SIZE - 2
    assert f[4] == pr.TELEMETRY and struct.unpack_from("<H", f, 5)[0] == 0x1234
    assert f[7] == pr.crc8(f[2:7])
    assert struct.unpack_from("<H", f, len(f) - 2)[0] == pr.crc16(f[2:-2])
    (frame,) = pr.FrameDecoder().feed(f)
    m = pr.decode_payload(frame)
    assert m["t_us"] == 123456 and m["sp_seq"] == 7 and list(m["counts"]) == [1, -2]
    assert m["boot_id"] == 0xC0FFEE01 and m["cmd_seq"] == 9 and m["fault"] == 0
    np.testing.assert_allclose(m["voltage"], [1.5, -1.5])


def test_every_message_round_trips():
    gains = {k: np.array([float(i), float(i) + 0.5]) for i, k in enumerate(pr.GAIN_NAMES)}
    frames = [pr.set_point(1, 5, [0.1, 0.2], [0.3, 0.4]), pr.set_gains(2, gains),
              pr.command(pr.ENABLE, 3), pr.command(pr.DISABLE, 4), pr.command(pr.HEARTBEAT, 5),
              pr.ack(6, pr.ENABLE, 3), pr.nack(7, pr.SET_POINT, 1, pr.NACK_NOT_FINITE),
              pr.fault(8, pr.FAULT_WATCHDOG, pr.FLAG_HOLD, 99), pr.hello(9),
              pr.command(pr.CLEAR_FAULT, 10), pr.info(11, INFO_FIELDS)]
    dec = pr.FrameDecoder()
    got = dec.feed(b"".join(frames))
    assert [f.seq for f in got] == list(range(1, 12))
    msgs = [pr.decode_payload(f) for f in got]
    np.testing.assert_allclose(msgs[0]["qd"], [0.3, 0.4], rtol=1e-6)
    np.testing.assert_allclose(msgs[1]["values"][-2:], gains["v_max"])  # gain-major, last
    assert msgs[6] == {"msg_id": pr.SET_POINT, "seq": 1, "reason": pr.NACK_NOT_FINITE}
    assert msgs[7] == {"code": pr.FAULT_WATCHDOG, "flags": pr.FLAG_HOLD, "t_us": 99}
    assert msgs[8] == {"version": pr.PROTOCOL_VERSION} and msgs[9] == {}
    info = msgs[10]
    assert info["firmware_id"] == "test-fw" and info["boot_id"] == 0xDEADBEEF
    np.testing.assert_allclose(info["limit_hi"], [1.5, 0.75])
    assert {k: v for k, v in info.items() if not isinstance(v, np.ndarray)} == {
        k: v for k, v in INFO_FIELDS.items() if not isinstance(v, list)}


INFO_FIELDS = dict(version=pr.PROTOCOL_VERSION, n=2, boot_id=0xDEADBEEF, t_us=12345,
                   control_rate_hz=1000, watchdog_hold_ms=100, watchdog_disable_ms=500,
                   supported=0xFE, controllers=1, clock_scale=1.0, firmware_id="test-fw",
                   counts_per_rev=[16384.0, 4096.0], reduction=[14.0, 1.0],
                   limit_lo=[-1.5, -0.75], limit_hi=[1.5, 0.75])


def test_max_joints_fit_every_message():
    """MAX_JOINTS is the largest n whose every per-joint message fits one frame."""
    n = pr.MAX_JOINTS
    z = [0.0] * n
    info = dict(INFO_FIELDS, n=n, counts_per_rev=z, reduction=z, limit_lo=z, limit_hi=z)
    for frame in (pr.info(0, info), pr.set_point(0, 0, z, z),
                  pr.telemetry(0, 1, 0, 0, 0, 0, 0, [0] * n, z, z, z)):
        assert len(frame) <= pr.MAX_FRAME
    with pytest.raises(pr.ProtocolError):
        pr.info(0, dict(info, n=n + 1, counts_per_rev=z + [0.0], reduction=z + [0.0],
                        limit_lo=z + [0.0], limit_hi=z + [0.0]))


@pytest.mark.parametrize("controller,n", [(pr.CONTROLLER_CASCADED_PI, 2),
                                          (pr.CONTROLLER_STABILISED, 3),
                                          (pr.CONTROLLER_STABILISED, pr.MAX_JOINTS)])
def test_set_gains_in_parts_carries_any_joint_count(controller, n):
    """SET_GAINS carries every gain of either controller for up to MAX_JOINTS joints
    (the 3-axis stabilised controller's 17 gains: two parts), reassembled exactly."""
    names = pr.GAIN_SETS[controller]
    gains = {k: np.arange(n) + 10.0 * i + 0.25 for i, k in enumerate(names)}
    frames = pr.set_gains_parts(5, gains, controller)
    assert all(len(f) <= pr.MAX_FRAME for f in frames)
    got = {}
    msgs = [pr.decode_payload(f) for f in pr.FrameDecoder().feed(b"".join(frames))]
    assert [m["last"] for m in msgs] == [0] * (len(msgs) - 1) + [1]
    for m in msgs:
        assert m["controller"] == controller and m["n"] == n
        for k in range(m["count"]):
            got[names[m["first"] + k]] = m["values"][k * n:(k + 1) * n]
    assert set(got) == set(names)
    for k in names:
        np.testing.assert_allclose(got[k], gains[k])
    if controller == pr.CONTROLLER_STABILISED and n == 3:
        assert len(frames) == 2


def test_partial_frame_is_dropped_after_the_inter_byte_timeout():
    """Finding 5 (decoder): a truncated SET_POINT then a DISABLE, then silence: the
    DISABLE comes out once the line has been quiet for INTER_BYTE_TIMEOUT_S, not after
    MAX_FRAME more bytes (or never)."""
    from gimbal_jax.hil.timing import INTER_BYTE_TIMEOUT_S as TO

    cut = pr.set_point(1, 0, [0.1, 0.2], [0.0, 0.0])[:12]
    dis = pr.command(pr.DISABLE, 2)
    dec = pr.FrameDecoder()
    assert dec.feed(cut + dis, now=0.0) == []          # the DISABLE sits inside the claim
    assert dec.expire(TO * 0.5) == []                  # not yet quiet long enough
    got = dec.expire(TO * 1.01)
    assert [(f.msg_id, f.seq) for f in got] == [(pr.DISABLE, 2)] and dec.timeouts == 1
    # the same with the DISABLE arriving after the silence: the stale head goes first
    dec = pr.FrameDecoder()
    assert dec.feed(cut, now=0.0) == []
    assert dec.expire(TO * 2) == [] and not dec.buf
    assert [f.msg_id for f in dec.feed(dis, now=TO * 2)] == [pr.DISABLE]


def test_foreign_version_is_counted_and_named():
    """Finding 8 (decoder): a CRC-valid header of another version is a bad header whose
    version is remembered, so the host can name both sides."""
    old = pr.encode_frame(pr.TELEMETRY, 3, b"\0" * 20, version=1)
    dec = pr.FrameDecoder()
    assert dec.feed(old * 3) == []
    assert dec.bad_headers == 3 and dec.foreign_version == 1


def test_bad_payload_and_length_bounds():
    with pytest.raises(pr.ProtocolError):
        pr.encode_frame(pr.SET_POINT, 0, bytes(pr.MAX_PAYLOAD + 1))
    with pytest.raises(pr.ProtocolError):
        pr.decode_payload(pr.Frame(pr.SET_POINT, 0, b"\x00\x00"))
    with pytest.raises(pr.ProtocolError):
        pr.decode_payload(pr.Frame(0x7F, 0, b""))
    # a header with a length above the bound is rejected before the length is used
    head = bytes([pr.PROTOCOL_VERSION, 0xFF, pr.SET_POINT, 0, 0])
    bad = pr.START + head + bytes([pr.crc8(head)])
    good = pr.command(pr.HEARTBEAT, 9)
    dec = pr.FrameDecoder()
    assert [f.seq for f in dec.feed(bad + good)] == [9]
    assert dec.bad_headers == 1


def test_resync_after_bad_crc_and_truncation():
    a, b, c = (pr.command(pr.HEARTBEAT, s) for s in (1, 2, 3))
    corrupt = bytearray(b)
    corrupt[-3] ^= 0x40
    dec = pr.FrameDecoder()
    got = dec.feed(a + bytes(corrupt) + a[:6] + c)   # bad CRC, then a truncated frame
    assert [f.seq for f in got] == [1, 3]
    assert dec.crc_errors >= 2 and dec.resyncs >= 1


def test_byte_at_a_time_equals_bulk():
    stream = b"junk" + pr.set_point(1, 2, [0.1], [0.2]) + b"\xa5" + pr.command(pr.ENABLE, 2)
    d1, d2 = pr.FrameDecoder(), pr.FrameDecoder()
    bulk = d1.feed(stream)
    single = [f for i in range(len(stream)) for f in d2.feed(stream[i:i + 1])]
    assert bulk == single and len(bulk) == 2



@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=600), st.integers(1, 64))
def test_random_bytes_never_raise_nor_yield_bad_frames(data, chunk):
    dec = pr.FrameDecoder()
    for i in range(0, len(data), chunk):
        for f in dec.feed(data[i:i + chunk]):
            raw = pr.encode_frame(f.msg_id, f.seq, f.payload)
            # every yielded frame is a CRC-valid frame that occurs in the input
            assert raw in data
            assert pr.crc16(raw[2:-2]) == struct.unpack_from("<H", raw, len(raw) - 2)[0]
            try:
                pr.decode_payload(f)
            except pr.ProtocolError:
                pass


frames_st = st.builds(lambda mid, seq, payload: pr.encode_frame(mid, seq, payload),
                      st.sampled_from(sorted(pr.MESSAGE_NAMES)), st.integers(0, 0xFFFF),
                      st.binary(max_size=pr.MAX_PAYLOAD))


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300), frames_st, st.binary(max_size=300), st.integers(1, 97))
def test_valid_frame_survives_garbage_around_it(before, frame, after, chunk):
    # A false header inside the garbage may claim up to MAX_PAYLOAD bytes; the scan
    # resumes after that many, so MAX_FRAME more bytes always flush the frame out.
    stream = before + frame + after + bytes(pr.MAX_FRAME)
    dec = pr.FrameDecoder()
    got = []
    for i in range(0, len(stream), chunk):
        got += dec.feed(stream[i:i + chunk])
    want = next(iter(pr.FrameDecoder().feed(frame)))
    assert want in got


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 0xFFFF), st.lists(st.booleans(), min_size=1, max_size=200))
def test_sequence_gaps_are_detected(start, keep):
    seqs = [(start + i) & 0xFFFF for i in range(len(keep) + 1)]
    received = [seqs[0]] + [s for s, k in zip(seqs[1:], keep) if k]
    dropped_inside = sum(1 for k in keep[:max(i for i, k in enumerate(keep) if k) + 1]
                         if not k) if any(keep) else 0
    stream = b"".join(pr.command(pr.HEARTBEAT, s) for s in received)
    tr = pr.SeqTracker()
    for f in pr.FrameDecoder().feed(stream):
        tr.update(f.seq)
    assert tr.missing == dropped_inside
    runs = 0
    prev = True
    for k in (keep[:max(i for i, k in enumerate(keep) if k) + 1] if any(keep) else []):
        if not k and prev:
            runs += 1
        prev = k
    assert tr.gaps == runs


def test_seq_tracker_wraps_and_ignores_duplicates():
    tr = pr.SeqTracker()
    got = [tr.update(s) for s in (65534, 65535, 0, 1, 1, 3, 2, 4)]
    assert got == [0, 0, 0, 0, -1, 1, 0, 0]        # 2 after 3: late, not a replay
    assert tr.gaps == 1 and tr.missing == 0 and tr.late == 1
    assert tr.duplicates == 1 and tr.replayed == 0
    assert tr.unwrapped(4) == 65536 + 4


def test_seq_tracker_takes_late_frames_and_drops_repeats_and_replays():
    """A control frame sent ahead of queued telemetry arrives before frames numbered
    earlier: those are late (taken, no longer missing), not replays; a number seen
    before is a duplicate; an older one outside the window is a replay."""
    t = pr.SeqTracker()
    assert t.update(10) == 0
    assert t.update(13) == 2 and t.missing == 2          # 11, 12 not here yet
    assert not t.is_old(11)
    assert t.update(11) == 0 and t.update(12) == 0       # late, in order of the lane
    assert (t.late, t.missing, t.last) == (2, 0, 13)
    assert t.is_old(12) and t.update(12) == -1           # older and seen: a replay
    assert t.replayed == 2                               # is_old counted one too
    assert t.update(13) == -1 and t.duplicates == 1      # the last again: a duplicate
    assert t.update(14) == 0
    old = (14 - pr.SEQ_WINDOW - 1) & 0xFFFF
    assert t.update(old) == -1 and t.replayed == 3       # outside the window
    for q in range(15, 15 + 3 * pr.SEQ_WINDOW):          # across the u16 wrap too
        assert t.update(q & 0xFFFF) == 0
    assert len(t._seen) <= 2 * pr.SEQ_WINDOW + 1
