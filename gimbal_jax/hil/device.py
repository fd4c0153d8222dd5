"""Virtual gimbal: the motor-controller firmware behind the serial protocol (no JAX).

:class:`Firmware` is the device logic at the control rate (1 kHz): bytes in
(:meth:`Firmware.receive`, its own :class:`~gimbal_jax.hil.protocol.FrameDecoder`
on the device clock), frames out, over the NumPy plant twin
(:mod:`gimbal_jax.twin.gimbal`) and the cascaded PI of
:mod:`gimbal_jax.components.controller` — no second copy of either.

State machine (``Firmware.state``; the state is in every telemetry frame's flags and
latched-fault byte, so no lost frame hides it; times in :mod:`gimbal_jax.hil.timing`):

========  ===============================  ==========================================
state     event                            action → next state
========  ===============================  ==========================================
(boot)    power-up / reset                 new boot id, clock 0, setpoint cleared,
                                           motors off → OFF
OFF       ENABLE                           controller reset, setpoint cleared, hold the
                                           measured position, ACK → ENABLED
OFF       SET_POINT                        NACK_NOT_ENABLED
ENABLED   SET_POINT (|t − t_sp| ≤ 0.1 s)   follow q + q̇ (t − t_sp) (≤ EXTRAPOLATE_S)
ENABLED   SET_POINT outside that window    NACK_STALE
ENABLED   ENABLE                           ACK (no change)
ENABLED   no HEARTBEAT for 0.1 s           hold the measured position, FAULT_WATCHDOG
                                           → HOLD
ENABLED   counts stuck 50 ms at ≥ ½ v_max  motors off, FAULT_ENCODER → FAULTED
HOLD      ENABLE                           setpoint cleared, hold the measured
                                           position, ACK → ENABLED
HOLD      SET_POINT                        NACK_NOT_ENABLED (the hold is kept)
HOLD      no HEARTBEAT for 0.5 s           motors off, FAULT_HOST_SILENT → FAULTED
ENABLED,  DISABLE                          motors off, setpoint cleared, ACK → OFF
HOLD
FAULTED   ENABLE                           NACK_FAULTED (the fault survives ENABLE)
FAULTED   CLEAR_FAULT                      fault cleared, ACK → OFF
FAULTED   DISABLE                          ACK (motors already off)
any       HELLO                            INFO
any       HEARTBEAT                        watchdog restarted
any       partial frame, 5 ms silence      partial frame dropped (parser timeout)
OFF       TEST_MODE (if supported)         ACK, then the mode (hil/transport.py plays it)
ENABLED,  TEST_MODE                        NACK_STATE (test modes need the motors off)
HOLD, FAULTED
ENABLED   SET_TARGET (with a solver)       solve it on board, follow the solution as a
                                           SET_POINT (NACK_NOT_SOLVED: nothing applied)
any       SET_TARGET (no solver)           NACK_UNKNOWN (not advertised in INFO)
========  ===============================  ==========================================

On-board IK (optional, docs/protocol.md "On-board IK"): with ``solver`` (a
:class:`gimbal_jax.runtime.RuntimeSolver`, the NumPy runtime of an exported artifact)
the device advertises SET_TARGET and turns each one into a setpoint itself
(:meth:`Firmware.solve_target`).

The controller is the config's (``controller``: the cascaded PI of
components/controller.py, or the stabilised one of components/stabilised.py, with
twin/gimbal.py ``controller_gains``' gains — those ``gimbal-jax simulate`` uses); INFO
advertises it, SET_GAINS replaces its gains (the other controller's set: NACK
unsupported).  Every reference is clamped to the joint limits, and a voltage that would drive a joint
further past a limit is cut (``FLAG_AT_LIMIT``).  SET_GAINS (cascaded PI's gains, in
parts) is staged and applied atomically with its last part.

:class:`gimbal_jax.hil.server.VirtualDevice` serves it on a pseudo-terminal;
:class:`gimbal_jax.hil.loopback.LoopbackLink` in-process.
"""
from __future__ import annotations

import random

import numpy as np

from ..components import controller as _ctl
from ..components import stabilised as _stab
from ..status import Status
from ..twin.gimbal import KinematicPlant, PlantTwin, gravity_torque
from . import protocol as pr
from . import timing as T

__all__ = ["DEFAULT_GAINS", "FIRMWARE_ID", "Firmware", "OFF", "ENABLED", "HOLD", "FAULTED"]

#: the default controller gains (per joint): components/controller.py's one copy
DEFAULT_GAINS = _ctl.DEFAULT_GAINS
FIRMWARE_ID = "gjx-virt"
OFF, ENABLED, HOLD, FAULTED = "off", "enabled", "hold", "faulted"

_CONTROLLERS = {"cascaded_pi": pr.CONTROLLER_CASCADED_PI,
                "stabilised": pr.CONTROLLER_STABILISED}
_SUPPORTED = sum(1 << k for k, lay in pr.LAYOUTS.items()
                 if lay.sender == "host" and k not in (pr.TEST_MODE, pr.SET_TARGET))
#: the solver statuses (gimbal_jax.status) whose angles SET_TARGET applies: solved, or the
#: nearest pose inside the limits; any other is NACK_NOT_SOLVED
SOLVED = (Status.OK, Status.CLAMPED, Status.SINGULAR)


class Firmware:
    """Device logic, one :meth:`tick` per control period ``dt`` (s).

    Outputs are ``(builder, args)`` tuples (a :mod:`protocol` builder and its
    arguments after the sequence number); the transport numbers and sends them."""

    def __init__(self, plant: PlantTwin, dt: float = 1e-3, gains: dict | None = None,
                 watchdog_s: float = T.WATCHDOG_HOLD_S,
                 watchdog_disable_s: float = T.WATCHDOG_DISABLE_S,
                 extrapolate_s: float = T.EXTRAPOLATE_S,
                 stuck_encoder_after_s: float | None = None, stuck_joint: int = 0,
                 boot_seed: int | None = None, version: int = pr.PROTOCOL_VERSION,
                 controller: str = "cascaded_pi", solver=None):
        if controller not in _CONTROLLERS:
            raise ValueError(f"controller {controller!r}: expected one of {tuple(_CONTROLLERS)}")
        self.controller = controller
        self.controller_id = _CONTROLLERS[controller]
        self.plant = plant
        self.n = plant.n
        self.dt = float(dt)
        self.initial_gains = gains or DEFAULT_GAINS
        lim = plant.params["limits"]
        self.lo, self.hi = lim[:, 0].copy(), lim[:, 1].copy()
        self.watchdog_s = watchdog_s
        self.watchdog_disable_s = watchdog_disable_s
        self.extrapolate_s = extrapolate_s
        self.stuck_after = stuck_encoder_after_s
        self.stuck_joint = stuck_joint
        self.version = version
        self.clock_scale = 1.0       # device s per real s (INFO); the server sets its speed
        self.overrun = False         # set by the server when a period was missed
        self._rng = random.Random(boot_seed)
        self.boots = 0
        self.limit_clamps = 0
        #: TEST_MODE's player: ``hook(mode, duration_s, argument) -> bool`` (supported);
        #: None: TEST_MODE is not supported (NACK_UNKNOWN, not advertised in INFO)
        self.test_hook = None
        #: on-board IK: a RuntimeSolver of the plant's chain (None: SET_TARGET unsupported)
        self.solver = solver
        self.solves = 0            # on-board solves (two per SET_TARGET applied)
        self.not_solved = 0        # SET_TARGETs refused NACK_NOT_SOLVED
        self.last_solve = None     # the last SET_TARGET's SolveInfo (of its first solve)
        self.reboot()

    # ---------------------------------------------------------------- boot
    def reboot(self):
        """Power-up / reset: a new boot id, the clock at 0, motors off, setpoint and
        staged gains cleared, gains back to their defaults (RAM is lost)."""
        self.boot_id = self._rng.getrandbits(32) or 1
        self.boots += 1
        self.t = 0.0
        self.step_count = 0
        self.state = OFF
        self.fault_code = 0
        self.last_heartbeat = 0.0
        self.sp = None            # (t_s, q, qd)
        self.sp_seq = 0
        self.cmd_seq = 0
        self.hold_q = None
        self.stall_since = None
        self.stuck_counts = None
        self.last_counts = None
        self.gains = {k: np.broadcast_to(np.asarray(v, float), (self.n,)).copy()
                      for k, v in self.initial_gains.items()}
        self.staged = {}
        self.decoder = pr.FrameDecoder(self.version)
        counts, q_meas = self._read_encoder()
        self._reset_controller(q_meas)
        self.counts_now = counts
        self.v_cmd = np.zeros(self.n)
        self.flags = 0

    @property
    def enabled(self) -> bool:
        return self.state in (ENABLED, HOLD)

    @property
    def hold(self) -> bool:
        return self.state == HOLD

    def _reset_controller(self, q_meas):
        q = np.asarray(q_meas, float)
        if self.controller == "stabilised":
            self.cs = _stab.stab_init(np.asarray(self.plant.qd, float), q, np.zeros(self.n), np)
        else:
            self.cs = _ctl.controller_init(q, np)

    @property
    def t_us(self) -> int:
        return int(round(self.t * 1e6))

    def info_args(self) -> tuple:
        """INFO's fields (the arguments of :func:`protocol.info` after seq)."""
        dec = self.plant.decoding
        return (dict(version=self.version, boot_id=self.boot_id, t_us=self.t_us,
                     control_rate_hz=int(round(1.0 / self.dt)),
                     watchdog_hold_ms=int(round(self.watchdog_s * 1e3)),
                     watchdog_disable_ms=int(round(self.watchdog_disable_s * 1e3)),
                     supported=_SUPPORTED | ((1 << pr.TEST_MODE) if self.test_hook else 0)
                     | ((1 << pr.SET_TARGET) if self.solver is not None else 0),
                     controllers=1 << self.controller_id,
                     clock_scale=self.clock_scale, firmware_id=FIRMWARE_ID,
                     counts_per_rev=dec.counts_per_rev, reduction=dec.reduction,
                     limit_lo=self.lo, limit_hi=self.hi),)

    # ---------------------------------------------------------------- bytes in
    def receive(self, data: bytes) -> list[tuple]:
        """Bytes from the host at the current device time: a partial frame older than
        the inter-byte timeout is dropped first; returns the responses."""
        out = [r for f in self.decoder.expire(self.t) for r in self.handle(f)]
        return out + [r for f in self.decoder.feed(data, self.t) for r in self.handle(f)]

    # ---------------------------------------------------------------- messages
    def handle(self, frame: pr.Frame) -> list[tuple]:
        """Apply one host frame; returns responses as (builder, args) tuples."""
        mid, seq = frame.msg_id, frame.seq
        if mid == pr.SET_TARGET and self.solver is None:    # not implemented: any payload
            return [(pr.nack, (mid, seq, pr.NACK_UNKNOWN))]
        try:
            msg = pr.decode_payload(frame)
        except pr.ProtocolError:
            reason = pr.NACK_UNKNOWN if mid not in pr.LAYOUTS else pr.NACK_BAD_PAYLOAD
            return [(pr.nack, (mid, seq, reason))]
        nack = lambda reason: [(pr.nack, (mid, seq, reason))]
        ack = [(pr.ack, (mid, seq))]
        if mid == pr.HEARTBEAT:
            self.last_heartbeat = self.t
            return []
        if mid == pr.HELLO:
            return [(pr.info, self.info_args())]
        if mid == pr.SET_POINT:
            q, qd = msg["q"], msg["qd"]
            if q.shape[0] != self.n:
                return nack(pr.NACK_BAD_PAYLOAD)
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(qd))):
                return nack(pr.NACK_NOT_FINITE)
            t_sp, reason = self._fresh(msg["t_us"])
            if reason:
                return nack(reason)
            self.sp = (t_sp, q, qd)
            self.sp_seq = seq
            return []
        if mid == pr.SET_TARGET and self.solver is not None:
            return self._set_target(msg, seq)
        if mid == pr.ENABLE:
            if self.state == FAULTED:
                return nack(pr.NACK_FAULTED)
            self.last_heartbeat = self.t
            if self.state != ENABLED:      # OFF or HOLD: start from where the joints are
                _, q_meas = self._read_encoder()
                self._reset_controller(q_meas)
                self.hold_q = q_meas.copy()
                self.sp = None
                self.state = ENABLED
                if self.solver is not None:
                    self.solver.reset()    # each enabled run draws the same numbers
            self.cmd_seq = seq
            return ack
        if mid == pr.DISABLE:
            if self.state != FAULTED:
                self.state = OFF
            self.sp = None
            self.cmd_seq = seq
            return ack
        if mid == pr.CLEAR_FAULT:
            if self.state == FAULTED:
                self.state = OFF
            self.fault_code = 0
            self.stall_since = None
            self.cmd_seq = seq
            return ack
        if mid == pr.SET_GAINS:
            return self._set_gains(msg, mid, seq)
        if mid == pr.TEST_MODE and self.test_hook is not None:
            if self.state != OFF:
                return nack(pr.NACK_STATE)
            if not self.test_hook(msg["mode"], msg["duration_ms"] * 1e-3, msg["argument"]):
                return nack(pr.NACK_UNSUPPORTED)
            return ack
        return nack(pr.NACK_UNKNOWN)

    def _fresh(self, t_us):
        """(setpoint time s, NACK reason or 0) of a SET_POINT or SET_TARGET stamped
        ``t_us``: not enabled, then stale (farther than the extrapolation horizon from
        the device clock), as the core's ``Device::fresh``."""
        if self.state != ENABLED:
            return None, pr.NACK_NOT_ENABLED
        t_sp = self._unwrap_t(t_us)
        if abs(t_sp - self.t) > self.extrapolate_s:
            return t_sp, pr.NACK_STALE
        return t_sp, 0

    def _set_target(self, msg, seq):
        """SET_TARGET: checked as SET_POINT is (kind and zero length: bad payload, then
        finite, enabled, stale), solved (:meth:`solve_target`), then applied as the
        SET_POINT of its solution would be."""
        nack = lambda reason: [(pr.nack, (pr.SET_TARGET, seq, reason))]
        v = np.array([msg[k] for k in ("x", "y", "z", "vx", "vy", "vz")], np.float32)
        if msg["kind"] not in pr.TARGET_KINDS:
            return nack(pr.NACK_BAD_PAYLOAD)
        if not np.all(np.isfinite(v)):
            return nack(pr.NACK_NOT_FINITE)
        p, pd = v[:3], v[3:]
        with np.errstate(over="ignore"):       # float32, as the core: |v|² may be inf
            norm2 = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
        if not (norm2 > 0 and np.isfinite(norm2)):
            return nack(pr.NACK_BAD_PAYLOAD)
        t_sp, reason = self._fresh(msg["t_us"])
        if reason:
            return nack(reason)
        if msg["kind"] == pr.TARGET_DIRECTION:
            k = np.float32(pr.DIRECTION_M) / np.sqrt(norm2)
            p, pd = p * k, pd * k
        q_prev = self.sp[1] if self.sp is not None else self.hold_q
        q, qd, info = self.solve_target(p, pd, q_prev)
        self.last_solve = info
        if info.status not in SOLVED:
            self.not_solved += 1
            return nack(pr.NACK_NOT_SOLVED)
        self.sp = (t_sp, q, qd)
        self.sp_seq = seq
        return []

    def solve_target(self, p, pd, q_prev):
        """The on-board IK of one target: (q (n,) rad, q̇ (n,) rad/s, SolveInfo of q).

        p (3,) m, base frame, and its rate pd (3,) m/s, float32 (the wire's); q is the
        solve of p from q_prev (n,) rad, q̇ the difference to the solve of p moved on by
        its rate for ``FF_STEP_S`` (from q), over that step, each joint limited to ±the
        controller's ``omega_max``; float32 throughout, as the C++ core computes it
        (core/gjx_device.cpp ``Device::solve_target``)."""
        f32 = np.float32
        step = f32(T.FF_STEP_S)
        q, info = self.solver.solve(p.astype(np.float64), np.asarray(q_prev, np.float64))
        q = q.astype(f32)
        q2, _ = self.solver.solve((p + pd * step).astype(np.float64), q.astype(np.float64))
        self.solves += 2
        w = np.asarray(self.gains["omega_max"], f32)
        qd = np.clip((q2.astype(f32) - q) / step, -w, w)
        return q.astype(np.float64), qd.astype(np.float64), info

    def _set_gains(self, msg, mid, seq):
        names = pr.GAIN_SETS.get(msg["controller"])
        if msg["controller"] != self.controller_id:
            return [(pr.nack, (mid, seq, pr.NACK_UNSUPPORTED))]
        vals = msg["values"]
        first, count, n = msg["first"], msg["count"], msg["n"]
        if n != self.n or first + count > len(names):
            self.staged = {}
            return [(pr.nack, (mid, seq, pr.NACK_BAD_PAYLOAD))]
        if not np.all(np.isfinite(vals)):
            self.staged = {}
            return [(pr.nack, (mid, seq, pr.NACK_NOT_FINITE))]
        for k in range(count):
            self.staged[names[first + k]] = vals[k * n:(k + 1) * n].copy()
        if msg["last"]:
            staged, self.staged = self.staged, {}
            if set(staged) != set(names):   # a part was lost: apply nothing
                return [(pr.nack, (mid, seq, pr.NACK_BAD_PAYLOAD))]
            self.gains = staged
            self.cmd_seq = seq
        return [(pr.ack, (mid, seq))]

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

    def _fault(self, code, out):
        self.state = FAULTED
        self.fault_code = code
        self.sp = None
        out.append((pr.fault, (code, 0, self.t_us)))

    # ---------------------------------------------------------------- control period
    def tick(self) -> list[tuple]:
        """One control period: parser timeout, watchdog, controller, plant.  Returns
        the frames to send — responses and FAULTs first, TELEMETRY last."""
        out = [r for f in self.decoder.expire(self.t) for r in self.handle(f)]
        counts, q_meas = self._read_encoder()
        flags = 0
        silent = self.t - self.last_heartbeat
        if self.state == ENABLED and silent > self.watchdog_s:
            self.state, self.hold_q = HOLD, q_meas.copy()
            out.append((pr.fault, (pr.FAULT_WATCHDOG, pr.FLAG_HOLD, self.t_us)))
        if self.state == HOLD and silent > self.watchdog_disable_s:
            self._fault(pr.FAULT_HOST_SILENT, out)
        v = np.zeros(self.n)
        if self.enabled:
            if self.state == HOLD or self.sp is None:
                q_ref, ff = self.hold_q, np.zeros(self.n)
            else:
                t_sp, q_sp, qd_sp = self.sp
                q_ref, ff = pr.setpoint_reference(q_sp, qd_sp, self.t - t_sp,
                                                  self.extrapolate_s)
            clamped = np.clip(q_ref, self.lo, self.hi)
            if np.any(clamped != q_ref):
                flags |= pr.FLAG_AT_LIMIT
                self.limit_clamps += 1
                ff = np.where(clamped != q_ref, 0.0, ff)
            self.plant.ref = clamped
            v, self.cs = self._control(q_meas, clamped, ff)
            past = ((q_meas >= self.hi) & (v > 0)) | ((q_meas <= self.lo) & (v < 0))
            if np.any(past):
                flags |= pr.FLAG_AT_LIMIT
                v = np.where(past, 0.0, v)
            self._stall_check(v, counts, out)
            if not self.enabled:
                v = np.zeros(self.n)
        else:
            self._reset_controller(q_meas)
        self.last_counts = counts
        self.v_cmd = v
        self.plant.step(v, self.dt)
        self.step_count += 1
        self.t = self.step_count * self.dt
        if self.enabled:
            flags |= pr.FLAG_ENABLED
        if self.state == HOLD:
            flags |= pr.FLAG_HOLD
        if self.fault_code:
            flags |= pr.FLAG_FAULT
        if np.any(np.abs(v) >= self.gains["v_max"]):
            flags |= pr.FLAG_SATURATED
        if self.overrun:
            flags |= pr.FLAG_OVERRUN
            self.overrun = False
        flags |= pr.FLAG_GYRO
        self.flags = flags
        self.counts_now, _ = self._read_encoder()  # the reading at t_us, after the step
        out.append((pr.telemetry, (self.boot_id, self.t_us, flags, self.fault_code,
                                   self.sp_seq, self.cmd_seq, self.counts_now, self.plant.qd,
                                   v, self.plant.current)))
        return out

    def _control(self, q_meas, q_ref, ff):
        """The config's controller, one period: (voltage (n,), state)."""
        p = self.plant.params
        if self.controller == "stabilised":
            # the payload gyro's joint rate is the twin's joint rate (no gyro model);
            # the setpoint carries no acceleration: q̈_r = 0 (the governor supplies one)
            g = _stab.StabGains(**self.gains)
            v, cs, _ = _stab.stab_step(g, self.cs, q_meas, np.asarray(self.plant.qd, float),
                                       q_ref, ff, np.zeros(self.n),
                                       gravity_torque(p, q_meas), self.dt, p["gear_ratio"],
                                       p["resistance"], p["torque_constant"], p["back_emf"],
                                       np)
            return np.asarray(v, float), cs
        v, cs, _ = _ctl.controller_step(_ctl.gains_from_mapping(self.gains), self.cs, q_meas,
                                        q_ref, ff, self.dt, p["gear_ratio"], p["back_emf"], np)
        return v, cs

    def skip(self, k: int):
        """``k`` control periods missed (the server's process was starved): the clock
        advances as a hardware timer would, nothing is computed, FLAG_OVERRUN is set."""
        if k > 0:
            self.step_count += k
            self.t = self.step_count * self.dt
            self.overrun = True

    def _stall_check(self, v, counts, out):
        """Counts unchanged for ENCODER_STALL_S while the drive is strong: FAULT_ENCODER."""
        strong = np.abs(v) >= 0.5 * self.gains["v_max"]
        if isinstance(self.plant, KinematicPlant):
            strong = np.zeros(self.n, bool)
        if self.last_counts is not None and np.any(strong & (counts == self.last_counts)):
            self.stall_since = self.t if self.stall_since is None else self.stall_since
            if self.t - self.stall_since >= T.ENCODER_STALL_S:
                self._fault(pr.FAULT_ENCODER, out)
        else:
            self.stall_since = None
