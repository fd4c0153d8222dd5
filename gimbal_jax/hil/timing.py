"""The hardware link's timing contract: every timeout and tolerance of the host and the
device, in one place, each with its rationale (no JAX, no other imports).

All times are seconds.  Device times are on the device's clock, host times on the
host's monotonic clock.  The device publishes its own watchdog times in INFO, so a
host checks them instead of assuming them.
"""
from __future__ import annotations

# --------------------------------------------------------------------------- device side

#: Host period of HEARTBEAT frames.  Five of them fit in WATCHDOG_HOLD_S, so four
#: consecutive lost or late heartbeats never trip the watchdog.
HEARTBEAT_S = 0.02

#: No HEARTBEAT (nor ENABLE) for this long: the device holds the measured position
#: (FLAG_HOLD, FAULT_WATCHDOG).  100 ms spans a host GC pause or a USB hiccup; a held
#: joint at rest is safe for that long, a joint tracking a stale setpoint is not.
WATCHDOG_HOLD_S = 0.1

#: No HEARTBEAT for this long (since the last one, hold included): the device disables
#: its motors by itself and latches FAULT_HOST_SILENT.  Five times the hold time: the
#: host is presumed dead (its own link-loss timeout, TELEMETRY_TIMEOUT_S, is the same
#: 0.5 s, so both sides give up together), and a motor energised against gravity must
#: not be left holding indefinitely.
WATCHDOG_DISABLE_S = 0.5

#: A partial frame is dropped when no byte has arrived for this long.  A full frame
#: (MAX_FRAME = 138 bytes) takes 1.4 ms at 1 Mbaud and arrives in one or two USB
#: full-speed packets (1 ms frames), so 5 ms of silence inside a frame means its sender
#: stopped; the next frame (a DISABLE after a truncated SET_POINT) is then decoded at
#: once instead of after MAX_FRAME more bytes, or never on a quiet line.
INTER_BYTE_TIMEOUT_S = 0.005

#: A SET_POINT (t_sp, q, q̇) is followed as q + q̇ (t − t_sp) (before t_sp too) until this
#: long past t_sp, then held; it is also the largest |t − t_sp| the device accepts (older
#: or further ahead: NACK_STALE).  Five IK periods at 50 Hz.
EXTRAPOLATE_S = 0.1

#: The rate feed-forward is a difference of two IK solves this far apart, over this
#: step: the host planner's (the target at t and at t + FF_STEP_S, for SET_POINT's q̇)
#: and the device's with on-board IK (SET_TARGET's target and the target moved on by
#: its rate for FF_STEP_S).  Short enough to be the rate at t, long enough that the
#: solver's round-off (1e-6 rad in float32) stays below 1e-3 rad/s.
FF_STEP_S = 0.002

#: Encoder counts unchanged for this long while the drive is at ≥ 50 % of v_max: the
#: encoder is stuck (FAULT_ENCODER, motors off, latched).  50 control periods; a drive
#: at half its voltage moves a healthy joint many counts in that time.
ENCODER_STALL_S = 0.05

#: Telemetry frames the device keeps queued for a host that does not read (its send
#: buffer); past it the OLDEST telemetry is dropped first.  ACK/NACK/FAULT/INFO go out
#: before any telemetry and are never dropped for telemetry.  32 ms of 1 kHz telemetry:
#: a host that lags more than that gets stale data anyway.
TX_TELEMETRY_FRAMES = 32

# --------------------------------------------------------------------------- host side

#: HELLO is resent every HELLO_RETRY_S until INFO arrives, for at most HANDSHAKE_S.
HELLO_RETRY_S = 0.1
HANDSHAKE_S = 1.0

#: ENABLE / DISABLE / CLEAR_FAULT are resent every COMMAND_RETRY_S until acknowledged
#: (ACK, or a telemetry frame echoing the command's sequence in the state it asks for),
#: for at most COMMAND_DEADLINE_S; unconfirmed past it.  The retry period is 50
#: telemetry frames (a lost ACK costs 50 ms, not the run); the deadline is the
#: device's escalation time, after which a silent device disables itself anyway.
COMMAND_RETRY_S = 0.05
COMMAND_DEADLINE_S = 0.5

#: No telemetry for this long: the link is lost (reconnect).  Equal to
#: WATCHDOG_DISABLE_S, see there.
#:
#: The way out with the link gone: when a run ends (any reason) after this host sent
#: ENABLE, and its DISABLE meets a port error or not one frame within
#: COMMAND_DEADLINE_S, the host reconnects — the port reopened every 0.1 s until the
#: run's reconnect timeout (``HilOptions.reconnect_timeout_s``, 5 s) after the loss —
#: runs HELLO/INFO, never ENABLEs, sends DISABLE until acknowledged, then stops.  Only
#: if that fails: "DISABLE not confirmed", non-zero exit.  (A device reset seen in the
#: last frame before a re-enumerating USB port vanishes is the case that needs it.)
TELEMETRY_TIMEOUT_S = 0.5

#: The device clock may run this much slower or faster than the host's (a fraction):
#: crystals are good to 1e-4; 2 % leaves room for a virtual device stepped by a loaded
#: machine.  Device time further ahead of the host's than CLOCK_JUMP_S beyond that
#: rate is a clock jump (a fault).
CLOCK_RATE_TOLERANCE = 0.02
CLOCK_JUMP_S = 0.05

#: New telemetry frames whose device time does not advance for this long of host time:
#: the device clock is frozen (a fault).  50 frames at 1 kHz.
CLOCK_FROZEN_S = 0.05

#: A telemetry frame whose device time is more than STALE_AGE_S behind the freshest
#: frame's time line (the envelope of device time − host time, allowed to decay at
#: CLOCK_RATE_TOLERANCE) is stale: counted, logged, not used for control.  Half the
#: extrapolation horizon: a setpoint planned on older data would be applied late.
STALE_AGE_S = 0.05

#: Telemetry stale without a break for this long stops the run ("telemetry stale").
STALE_SUSTAINED_S = 0.25

#: ROUND_TRIP_COUNT consecutive round trips (SET_POINT → its echo in telemetry) longer
#: than ROUND_TRIP_LIMIT_S stop the run.  The limit is the extrapolation horizon: a
#: setpoint echoed later than that reached a device that had already stopped
#: extrapolating its predecessor.  Three in a row is 60 ms of such control at 50 Hz;
#: one slow echo (a descheduled host) is tolerated.
ROUND_TRIP_LIMIT_S = EXTRAPOLATE_S
ROUND_TRIP_COUNT = 3

#: After a reconnect or an unexpected HOLD, samples are left out of the statistics for
#: this long of device time (the gimbal slews back onto the trajectory).
RECOVER_S = 0.5

CONSTANTS = {k: v for k, v in dict(globals()).items() if k.isupper()}
