"""Virtual gimbal: the motor-controller firmware behind the serial protocol (no JAX).

:class:`Firmware` is the device logic at the control rate (1 kHz): it runs the
NumPy plant twin (:mod:`gimbal_jax.twin.plant`, the simulator's own twin) and
the cascaded PI of :mod:`gimbal_jax.components.controller` — no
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

:class:`gimbal_jax.hil.server.VirtualDevice` serves it on a pseudo-terminal.
"""
from __future__ import annotations

import numpy as np

from ..components import controller as _ctl
from ..twin.gimbal import KinematicPlant, PlantTwin
from . import protocol as pr

__all__ = ["DEFAULT_GAINS", "Firmware"]

#: the default controller gains (per joint): components/controller.py's one copy
DEFAULT_GAINS = _ctl.DEFAULT_GAINS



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
        self.cs = _ctl.controller_init(np.asarray(q_meas, float), np)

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
                q_ref, ff = self.cs.q_prev, np.zeros(self.n)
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
            v, self.cs, _ = _ctl.controller_step(_ctl.gains_from_mapping(self.gains), self.cs,
                                                 q_meas, clamped, ff, self.dt,
                                                 p["gear_ratio"], p["back_emf"], np)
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
