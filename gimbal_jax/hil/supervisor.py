"""The host's trust checks on what the device says (no JAX, no I/O): its clock
(:class:`ClockCheck`) and its round trips (:class:`RoundTrips`).  Constants and their
rationale: :mod:`gimbal_jax.hil.timing`.  Each check raises
:class:`~gimbal_jax.hil.link.LinkFault` with a short name when the device can no longer
be trusted, and otherwise says whether a frame is fresh.
"""
from __future__ import annotations

from . import timing as T
from .link import LinkFault

__all__ = ["ClockCheck", "RoundTrips"]

_WRAP = 1 << 32


class ClockCheck:
    """Device time against the host's, for one boot of the device.

    ``lead`` = device time − scale × host time of reading, per frame; its envelope
    (the freshest frames' time line, allowed to decay at CLOCK_RATE_TOLERANCE so a
    slightly slow device clock is not taken for staleness) gives each frame's age.
    ``update(t_us, t_host)`` → (device time s, unwrapped; age s; stale)."""

    def __init__(self, scale: float = 1.0):
        #: INFO's clock scale 0 declares a simulated clock (a virtual device stepping
        #: its plant as fast as the machine allows): only frozen and backwards time are
        #: checked then, age and jumps are not (there is no real-time line to measure)
        self.simulated = not scale > 0
        self.scale = 1.0 if self.simulated else float(scale)
        self.reset()

    def reset(self, t_us: int | None = None, t_host: float | None = None):
        """A new boot (or the INFO of the handshake: its time anchors the envelope, so
        telemetry queued before it is recognised as old)."""
        self.last_us = None
        self.t_dev = None
        self.env = None
        self.h_env = None
        self.frozen_since = None
        self.stale_since = None
        if t_us is not None:
            self.last_us = t_us
            self.t_dev = t_us * 1e-6
            self.env, self.h_env = self.t_dev - self.scale * t_host, t_host

    def update(self, t_us: int, t_host: float):
        if self.last_us is None:
            self.reset(t_us, t_host)
            return self.t_dev, 0.0, False
        d = (t_us - self.last_us) % _WRAP
        if d >= _WRAP // 2:
            raise LinkFault("clock_backwards",
                            f"device clock went backwards by {(_WRAP - d) * 1e-3:.3f} ms "
                            f"(same boot id)")
        if d == 0:
            self.frozen_since = t_host if self.frozen_since is None else self.frozen_since
            if t_host - self.frozen_since >= T.CLOCK_FROZEN_S:
                raise LinkFault("clock_frozen",
                                f"device clock frozen at {self.t_dev:.6f} s for "
                                f"{(t_host - self.frozen_since) * 1e3:.0f} ms of host time "
                                f"while telemetry kept coming")
        else:
            self.frozen_since = None
        self.last_us = t_us
        self.t_dev += d * 1e-6
        if self.simulated:
            return self.t_dev, 0.0, False
        lead = self.t_dev - self.scale * t_host
        dt = max(t_host - self.h_env, 0.0)
        # ahead of the envelope by more than (1 + tolerance) × host time allows: a jump
        if lead > self.env + self.scale * (T.CLOCK_JUMP_S + T.CLOCK_RATE_TOLERANCE * dt):
            raise LinkFault("clock_jump",
                            f"device clock jumped {(lead - self.env) * 1e3:.1f} ms ahead of "
                            f"the host's (bound {T.CLOCK_JUMP_S * 1e3:g} ms)")
        env = self.env - T.CLOCK_RATE_TOLERANCE * self.scale * dt
        self.env, self.h_env = max(lead, env), t_host
        age = (self.env - lead) / self.scale
        stale = age > T.STALE_AGE_S
        if stale:
            self.stale_since = t_host if self.stale_since is None else self.stale_since
            if t_host - self.stale_since >= T.STALE_SUSTAINED_S:
                raise LinkFault("telemetry_stale",
                                f"telemetry stale for {(t_host - self.stale_since) * 1e3:.0f}"
                                f" ms (age {age * 1e3:.0f} ms, bound "
                                f"{T.STALE_AGE_S * 1e3:g} ms)")
        else:
            self.stale_since = None
        return self.t_dev, age, stale


class RoundTrips:
    """SET_POINT → echo round trips; ROUND_TRIP_COUNT in a row over the bound stop."""

    def __init__(self):
        self.over = 0

    def update(self, rtt_s: float):
        self.over = self.over + 1 if rtt_s > T.ROUND_TRIP_LIMIT_S else 0
        if self.over >= T.ROUND_TRIP_COUNT:
            raise LinkFault("round_trip",
                            f"round trip {rtt_s * 1e3:.1f} ms, over "
                            f"{T.ROUND_TRIP_LIMIT_S * 1e3:g} ms {self.over} times in a row")
