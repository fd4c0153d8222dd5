"""Virtual gimbal: the motor-controller firmware behind the serial protocol (no JAX).

:class:`Firmware` is the device logic at the control rate (1 kHz): it runs the
NumPy plant twin (:mod:`gimbal_jax.runtime.plant`, the simulator's own twin) and
the cascaded PI of :func:`gimbal_jax.runtime.closed_loop.controller_step` — no
second copy of either.  Device behaviour:

* the motors are off (0 V, controller reset) until ENABLE, and after DISABLE;
* every reference is clamped to the joint limits, and a voltage that would drive a
  joint further past a limit is cut (``FLAG_AT_LIMIT``);
* a watchdog: no HEARTBEAT for ``watchdog_s`` (100 ms) of device time means hold
  the measured position and send one FAULT (``FAULT_WATCHDOG``) until the next ENABLE;
* a stalled encoder (counts unchanged for 50 ms while the drive is at ≥ 50 % of
  v_max) disables the motors and sends ``FAULT_ENCODER``;
* a SET_POINT ``(t_sp, q, q̇)`` is followed as q_ref(t) = q + q̇ (t − t_sp) for up to
  ``extrapolate_s`` (then held), with q̇ as the rate feed-forward.

:class:`VirtualDevice` serves the firmware on the master side of a real
pseudo-terminal (``os.openpty``), in real time or ``speed`` times faster, with
optional fault injection (:class:`Faults`) on what it transmits.  With ``link`` it
keeps a symlink to the pty slave, which it removes on a simulated unplug and
re-creates (pointing at a fresh pty) when the device "comes back".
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

import numpy as np

from . import plant as P
from . import protocol as pr
from .closed_loop import controller_step

__all__ = ["DEFAULT_GAINS", "Faults", "Firmware", "KinematicPlant", "PlantTwin",
           "VirtualDevice", "encoder_scale"]

#: the default controller gains (per joint) — the values of
#: ``gimbal_jax.sim.controller.default_gains`` (checked equal in the tests)
DEFAULT_GAINS = {"kp_pos": 50.0, "ki_pos": 50.0, "kp_vel": 1.0, "ki_vel": 10.0, "k_ff": 1.0,
                 "k_emf": 1.0, "vel_filter_hz": 150.0, "omega_max": 4.0, "v_max": 12.0}


# --------------------------------------------------------------------------- plant adapter

class PlantTwin:
    """The one place that calls the NumPy plant twin (``runtime.plant``):
    ``params_from_config``, ``init``, ``step_info``, ``encoder_reading``.

    substeps: optional override of ``plant.substeps`` (fewer is faster and less
    accurate; ``rigid_every`` is reduced to divide it)."""

    def __init__(self, config, q0=None, substeps: int | None = None, seed: int | None = None):
        p = P.params_from_config(config)
        if substeps is not None:
            k = int(substeps)
            p["substeps"] = k
            r = min(int(p.get("rigid_every", 1)), k)
            while k % r:
                r -= 1
            p["rigid_every"] = r
        self.params = p
        self.n = p["origins"].shape[0]
        self.rng = np.random.default_rng(seed) if seed is not None else None
        self.state = P.init(p, np.zeros(self.n) if q0 is None else q0)
        self.voltage = np.zeros(self.n)
        self.current = np.zeros(self.n)

    def step(self, voltage, dt: float):
        self.state, info = P.step_info(self.params, self.state, voltage, np.zeros(self.n), dt)
        self.voltage = np.asarray(info.voltage, float)
        self.current = np.asarray(info.current_mean, float)

    def encoder(self):
        """(counts (n,) int, load angle (n,) rad)."""
        noisy = self.rng if float(np.max(self.params["encoder_noise_counts"])) > 0 else None
        return P.encoder_reading(self.params, self.state, noisy)

    @property
    def q(self):
        return self.state.q

    @property
    def qd(self):
        return self.state.qd

    def counts_to_angle(self, counts):
        p = self.params
        return np.asarray(counts) * (2 * np.pi / p["encoder_counts_per_rev"]) / np.where(
            p["encoder_on_motor"] > 0.5, p["gear_ratio"], 1.0)


class KinematicPlant(PlantTwin):
    """Ideal actuators (the joint angle is the clamped reference, no dynamics): a cheap
    stand-in that measures the link and the host loop, not the gimbal."""

    def step(self, voltage, dt: float):
        ref = getattr(self, "ref", None)
        if ref is not None:
            q = np.asarray(ref, float)
            qd = (q - self.state.q) / dt
            self.state = self.state._replace(q=q, qd=qd, theta=q * self.params["gear_ratio"],
                                             omega=qd * self.params["gear_ratio"])
        self.ref = None
        self.voltage = np.asarray(voltage, float)


def encoder_scale(config) -> np.ndarray:
    """rad of load angle per encoder count, (n,), from a config (host side)."""
    hw = config.hardware
    n = config.gimbal.n_joints
    cpr = hw.encoder.cpr * hw.encoder.quadrature
    ratio = hw.gearhead.ratio if hw.encoder.side == "motor" else 1.0
    return np.full(n, 2 * math.pi / cpr / ratio)


# --------------------------------------------------------------------------- firmware

class Firmware:
    """Device logic, one :meth:`tick` per control period ``dt``."""

    def __init__(self, plant: PlantTwin, dt: float = 1e-3, gains: dict | None = None,
                 watchdog_s: float = 0.1, extrapolate_s: float = 0.1,
                 stuck_encoder_after_s: float | None = None, stuck_joint: int = 0):
        self.plant = plant
        n = self.n = plant.n
        self.dt = float(dt)
        self.gains = {k: np.full(n, float(v)) for k, v in (gains or DEFAULT_GAINS).items()}
        lim = plant.params["limits"]
        self.lo, self.hi = lim[:, 0].copy(), lim[:, 1].copy()
        self.watchdog_s = watchdog_s
        self.extrapolate_s = extrapolate_s
        self.stuck_after = stuck_encoder_after_s
        self.stuck_joint = stuck_joint
        self.t = 0.0
        self.step_count = 0
        self.enabled = False
        self.hold = False
        self.fault_code = 0
        self.last_heartbeat = 0.0
        self.sp = None            # (t_s, q, qd)
        self.sp_seq = 0
        self.hold_q = None
        self.stuck_counts = None
        self.stall_since = None
        self.last_counts = None
        counts, q_meas = plant.encoder()
        self._reset_controller(q_meas)
        self.v_cmd = np.zeros(n)
        self.flags = 0
        self.limit_clamps = 0

    def _reset_controller(self, q_meas):
        z = np.zeros(self.n)
        self.cs = {"q_prev": np.asarray(q_meas, float), "omega_hat": z, "int_pos": z,
                   "int_vel": z}

    @property
    def t_us(self) -> int:
        return int(round(self.t * 1e6))

    # ---------------------------------------------------------------- messages
    def handle(self, frame: pr.Frame) -> list[tuple]:
        """Apply one host frame; returns responses as (builder, args) tuples."""
        mid = frame.msg_id
        try:
            msg = pr.decode_payload(frame)
        except pr.ProtocolError:
            reason = pr.NACK_UNKNOWN if mid not in pr.MESSAGE_NAMES else pr.NACK_BAD_PAYLOAD
            return [(pr.nack, (mid, frame.seq, reason))]
        if mid == pr.HEARTBEAT:
            self.last_heartbeat = self.t
            return []
        if mid == pr.SET_POINT:
            q, qd = msg["q"], msg["qd"]
            if q.shape[0] != self.n or not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                return [(pr.nack, (mid, frame.seq, pr.NACK_NOT_FINITE if q.shape[0] == self.n
                                   else pr.NACK_BAD_PAYLOAD))]
            self.sp = (self._unwrap_t(msg["t_us"]), q, qd)
            self.sp_seq = frame.seq
            return []
        if mid == pr.ENABLE:
            self.last_heartbeat = self.t
            if not self.enabled or self.hold or self.fault_code:
                _, q_meas = self._read_encoder()
                self._reset_controller(q_meas)
            self.enabled, self.hold, self.fault_code = True, False, 0
            return [(pr.ack, (mid, frame.seq))]
        if mid == pr.DISABLE:
            self.enabled = False
            self.hold = False
            return [(pr.ack, (mid, frame.seq))]
        if mid == pr.SET_GAINS:
            if any(v.shape[0] != self.n or not np.all(np.isfinite(v)) for v in msg.values()):
                return [(pr.nack, (mid, frame.seq, pr.NACK_NOT_FINITE))]
            self.gains = {k: np.asarray(v, float) for k, v in msg.items()}
            return [(pr.ack, (mid, frame.seq))]
        return [(pr.nack, (mid, frame.seq, pr.NACK_UNKNOWN))]

    def _unwrap_t(self, t_us: int) -> float:
        """Device time (s) of a u32 µs stamp, the wrap nearest now."""
        now = self.t_us
        d = (t_us - now) & 0xFFFFFFFF
        if d >= 0x80000000:
            d -= 0x100000000
        return (now + d) * 1e-6

    def _read_encoder(self):
        counts, angle = self.plant.encoder()
        if self.stuck_after is not None and self.t >= self.stuck_after:
            if self.stuck_counts is None:
                self.stuck_counts = counts.copy()
            counts = counts.copy()
            counts[self.stuck_joint] = self.stuck_counts[self.stuck_joint]
            angle = self.plant.counts_to_angle(counts)
        return counts, angle

    # ---------------------------------------------------------------- control period
    def tick(self) -> list[tuple]:
        """One control period: controller, plant, watchdog.  Returns the frames to
        send (builder, args) — TELEMETRY always, FAULT on an event."""
        out = []
        counts, q_meas = self._read_encoder()
        flags = 0
        if self.enabled and not self.hold and self.t - self.last_heartbeat > self.watchdog_s:
            self.hold, self.hold_q = True, q_meas.copy()
            out.append((pr.fault, (pr.FAULT_WATCHDOG, pr.FLAG_HOLD, self.t_us)))
        v = np.zeros(self.n)
        if self.enabled:
            if self.hold:
                q_ref, ff = self.hold_q, np.zeros(self.n)
            elif self.sp is None:
                q_ref, ff = self.cs["q_prev"], np.zeros(self.n)
            else:
                t_sp, q_sp, qd_sp = self.sp
                age = self.t - t_sp
                if age > self.extrapolate_s:
                    q_ref, ff = q_sp + qd_sp * self.extrapolate_s, np.zeros(self.n)
                else:
                    q_ref, ff = q_sp + qd_sp * max(age, 0.0), qd_sp
            clamped = np.clip(q_ref, self.lo, self.hi)
            if np.any(clamped != q_ref):
                flags |= pr.FLAG_AT_LIMIT
                self.limit_clamps += 1
                ff = np.where(clamped != q_ref, 0.0, ff)
            self.plant.ref = clamped
            p = self.plant.params
            v, self.cs = controller_step(self.gains, self.cs, q_meas, clamped, ff, self.dt,
                                         p["gear_ratio"], p["back_emf"])
            past = ((q_meas >= self.hi) & (v > 0)) | ((q_meas <= self.lo) & (v < 0))
            if np.any(past):
                flags |= pr.FLAG_AT_LIMIT
                v = np.where(past, 0.0, v)
            # stalled-encoder detection
            strong = np.abs(v) >= 0.5 * self.gains["v_max"]
            if isinstance(self.plant, KinematicPlant):
                strong = np.zeros(self.n, bool)
            if self.last_counts is not None and np.any(strong & (counts == self.last_counts)):
                self.stall_since = self.t if self.stall_since is None else self.stall_since
                if self.t - self.stall_since >= 0.05:
                    self.enabled = False
                    self.fault_code = pr.FAULT_ENCODER
                    v = np.zeros(self.n)
                    out.append((pr.fault, (pr.FAULT_ENCODER, 0, self.t_us)))
            else:
                self.stall_since = None
        else:
            self._reset_controller(q_meas)
        self.last_counts = counts
        self.v_cmd = v
        self.plant.step(v, self.dt)
        self.t = (self.step_count + 1) * self.dt
        self.step_count += 1
        if self.enabled:
            flags |= pr.FLAG_ENABLED
        if self.hold:
            flags |= pr.FLAG_HOLD
        if self.fault_code:
            flags |= pr.FLAG_FAULT
        if np.any(np.abs(v) >= self.gains["v_max"]):
            flags |= pr.FLAG_SATURATED
        flags |= pr.FLAG_GYRO
        self.flags = flags
        counts_now, _ = self._read_encoder()  # the reading at t_us, after the step
        out.insert(0, (pr.telemetry, (self.t_us, flags, self.sp_seq, counts_now, self.plant.qd,
                                      v, self.plant.current)))
        return out


# --------------------------------------------------------------------------- pty server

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
