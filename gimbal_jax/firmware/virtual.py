"""The firmware's own C++ core as the virtual device's logic (no JAX): :class:`NativeFirmware`
has the interface of :class:`gimbal_jax.hil.device.Firmware` that the device transport, the
loopback link and the pty server use (``receive``, ``tick``, ``skip``, ``reboot``, ``dt``,
``version``, ``clock_scale``, ``test_hook``), over the same NumPy plant twin, so the host
loop and the conformance suite run against the code that is flashed.

Frames come out of the core already encoded; they are handed on as ``(builder, args)``
tuples the transport numbers with its own sequence: TELEMETRY as
``protocol.telemetry_frame`` and its bytes (the transport decodes them only to apply a
telemetry fault), every other frame through ``protocol.renumber``; a frame keeps its bytes
when the core's sequence number is the transport's (the two count the same frames).

Over the plant twin's native port (``--plant-impl native``) a period is one call into the
core's library (host/gjx_twin_capi.cpp: the encoder reads, the controller, the cable and
cogging torque, the plant period, the frames), bit for bit the Python period it replaces
(tests/test_native_period.py); the Python period serves every other plant, and a stuck
encoder.

``gimbal-jax virtual-device --firmware native`` (cli/hil.py) makes a :class:`NativeFirmware`
where the Python device makes ``Firmware(plant, ...)`` and hands it to hil/server.py's
``VirtualDevice`` unchanged; :func:`load_core` builds the core first (or raises
:class:`~gimbal_jax.firmware.native.FirmwareBuildError`, one line).

What the pty server reads of a firmware beyond the transport's interface is here too:
``decoder.stats()`` (the core's own decoder's counters), ``t``, ``boot_id``,
``limit_clamps``.  Two differences from the Python device: the core parses with its own
decoder at protocol version 2 (the transport's ``protocol_version`` fault re-encodes the
frames the device sends, not what it accepts), and a late period on a simulated clock
(the server's ``overrun``) is not flagged — the core sets FLAG_OVERRUN for skipped
periods (:meth:`skip`) only, as the board's timer does."""
from __future__ import annotations

import random

import numpy as np

from ..components import disturbances as _dist
from ..hil import protocol as pr
from ..hil import timing as T
from ..twin.gimbal import KinematicPlant
from . import native

__all__ = ["NativeFirmware", "config_for_plant", "load_core"]


def config_for_plant(plant, dt: float, gains: dict | None = None,
                     controller: str = "cascaded_pi") -> native.Config:
    """The DeviceConfig of a plant twin (limits, encoder decoding, motor), the period
    ``dt`` (s), hil/timing.py times, and ``controller`` ("cascaded_pi" or "stabilised")
    with ``gains`` ({name: scalar or (n,)}, twin/gimbal.py ``controller_gains``' units;
    default for the cascaded PI: components/controller.py DEFAULT_GAINS)."""
    from ..components.controller import DEFAULT_GAINS
    from ..twin.gimbal import KinematicPlant
    stab = controller == "stabilised"
    if controller not in ("cascaded_pi", "stabilised"):
        raise ValueError(f"controller {controller!r}: expected cascaded_pi or stabilised")
    if stab and not gains:
        raise ValueError("the stabilised controller needs its gains (controller_gains)")
    gains = gains or DEFAULT_GAINS
    c = native.Config()
    c.n, c.has_gyro = plant.n, 1
    c.controller = pr.CONTROLLER_STABILISED if stab else pr.CONTROLLER_CASCADED_PI
    c.stall_check = 0 if isinstance(plant, KinematicPlant) else 1
    c.period_us = int(round(dt * 1e6))
    us = lambda s: int(round(s * 1e6))
    c.watchdog_hold_us, c.watchdog_disable_us = us(T.WATCHDOG_HOLD_S), us(T.WATCHDOG_DISABLE_S)
    c.extrapolate_us, c.inter_byte_timeout_us = us(T.EXTRAPOLATE_S), us(T.INTER_BYTE_TIMEOUT_S)
    c.encoder_stall_us = us(T.ENCODER_STALL_S)
    c.clock_scale = 1.0
    c.firmware_id = b"gjx-core"
    p, dec = plant.params, plant.decoding
    lim = p["limits"]
    for j in range(plant.n):
        c.counts_per_rev[j], c.reduction[j] = dec.counts_per_rev[j], dec.reduction[j]
        c.limit_lo[j], c.limit_hi[j] = lim[j, 0], lim[j, 1]
        c.gear_ratio[j], c.back_emf[j] = p["gear_ratio"][j], p["back_emf"][j]
        c.resistance[j], c.torque_constant[j] = p["resistance"][j], p["torque_constant"][j]
        group = c.stab[j] if stab else c.pi[j]
        for k in (native.STAB_GAINS if stab else native.PI_GAINS):
            setattr(group, k, float(np.broadcast_to(gains[k], (plant.n,))[j]))
    return c


_CORE = {}


def load_core(path: str | None = None) -> native.NativeCore:
    """The loaded core at ``path`` (default: the host build, made now if its sources
    changed; :class:`~gimbal_jax.firmware.native.FirmwareBuildError` if it cannot be)."""
    key = path or ""
    if key not in _CORE:
        _CORE[key] = native.NativeCore(path or native.build_library())
    return _CORE[key]


class _DecoderView:
    """``stats()`` of the device's own decoder, what the server reads of ``decoder``."""

    def __init__(self, fw):
        self.fw = fw

    def stats(self) -> dict:
        return self.fw.dev.decoder_stats()


class NativeFirmware:
    """The C++ core's Device over a plant twin, one :meth:`tick` per period ``dt`` (s).

    ``controller`` / ``gains``: as :func:`config_for_plant` (ignored with ``config``);
    ``stuck_encoder_after_s``: device s after which joint 0's counts freeze (a sensor
    fault, played on the counts the core reads).  The stabilised controller is given the
    gravity torque at the measured angle (N m, twin/gimbal.py ``gravity_torque``), as
    the Python device gives it; the Teensy layer passes 0 (no model on the board).
    ``solver``: a :class:`~gimbal_jax.firmware.native_solver.NativeSolver` of this build
    (firmware/onboard.py ``native_solver``): the core solves SET_TARGET on board."""

    def __init__(self, plant, dt: float = 1e-3, config: native.Config | None = None,
                 boot_seed: int | None = None, library: str | None = None,
                 controller: str = "cascaded_pi", gains: dict | None = None,
                 stuck_encoder_after_s: float | None = None, solver=None):
        self.plant = plant
        self._follows_ref = isinstance(plant, KinematicPlant)   # the others have dynamics
        self.n = plant.n
        self.dt = float(dt)
        self.core = load_core(library)
        self.config = config or config_for_plant(plant, self.dt, gains, controller)
        self.controller = ("stabilised" if self.config.controller == pr.CONTROLLER_STABILISED
                           else "cascaded_pi")
        self.stuck_after = stuck_encoder_after_s
        self._stuck_counts = None
        self.version = pr.PROTOCOL_VERSION   # the core speaks this version only
        self.overrun = False                 # set by the server; not passed on (see above)
        self._decoder = _DecoderView(self)
        self._test_hook = None               # TEST_MODE: offered once a hook is set
        self._clock_scale = float(self.config.clock_scale)
        self._rng = random.Random(boot_seed)
        self.solver = solver
        self.boots = 0
        self.reboot()
        self._fast = self._fast_period()

    # -------------------------------------------------------------- device interface
    @property
    def decoder(self):
        """The core's decoder (its counters); the transport's assignment is ignored."""
        return self._decoder

    @decoder.setter
    def decoder(self, _python_decoder):
        pass

    def _counts(self):
        counts, _ = self.plant.encoder()
        if self.stuck_after is not None and hasattr(self, "dev") and self.t >= self.stuck_after:
            if self._stuck_counts is None:
                self._stuck_counts = counts.copy()
            counts = counts.copy()
            counts[0] = self._stuck_counts[0]
        return counts

    def _sensors(self, for_control: bool = True):
        counts = self._counts()
        tau = None
        if for_control and self.controller == "stabilised":
            q = self.plant.counts_to_angle(counts)
            own = getattr(self.plant, "gravity_torque", None)   # the native plant's (C)
            if own is not None:
                tau = own(q)
            else:
                from ..twin.gimbal import gravity_torque
                tau = gravity_torque(self.plant.params, q)
        return native.sensors(counts, self.plant.qd, self.plant.current, tau)

    def reboot(self):
        """Power-up / reset: a new core Device (new boot id, clock 0, motors off)."""
        self.boot_id = self._rng.getrandbits(32) or 1
        self.boots += 1
        self.dev = native.NativeDevice(self.core, self.config, self.boot_id, self._sensors())
        self.dev.live_config.clock_scale = self._clock_scale
        self.dev.set_solver(self.solver)
        self._install_hook()

    @property
    def test_hook(self):
        return self._test_hook

    @test_hook.setter
    def test_hook(self, hook):
        """``hook(mode, duration_s, argument) -> bool`` (hil/device.py's), into the core."""
        self._test_hook = hook
        if hasattr(self, "dev"):
            self._install_hook()

    def _install_hook(self):
        h = self._test_hook
        self.dev.set_test_hook(None if h is None else
                               (lambda mode, dur_ms, arg: h(mode, dur_ms * 1e-3, arg)))

    @property
    def clock_scale(self) -> float:
        return self._clock_scale

    @clock_scale.setter
    def clock_scale(self, value: float):
        self._clock_scale = float(value)
        if hasattr(self, "dev"):
            self.dev.live_config.clock_scale = self._clock_scale

    def receive(self, data: bytes) -> list:
        return self._tuples(self.dev.receive(data))

    def _fast_period(self):
        """(packed plant constants, twin constants, command buffer) of the one-call period,
        or None where the Python period runs (not the native plant port,
        firmware/native_plant.py NativePlantTwin; a stuck encoder)."""
        # (the native plant port's interface, not its class: ``python -m`` runs a second
        # copy of a module)
        if getattr(self.plant, "twin_consts", None) is None or self.stuck_after is not None:
            return None
        pl = self.plant
        pl.cinfo[5] = pl.current           # what the first read reports (A)
        return (pl.packed(self.dt), pl.twin_consts(self.controller == "stabilised"),
                np.zeros(native.MAX_JOINTS, np.float32))

    def tick(self) -> list:
        if self._fast is not None:
            return self._tick_native()
        v, first = self.dev.control(self._sensors())
        v = v.astype(float)
        if self._follows_ref and self.state in ("enabled", "hold"):
            self.plant.ref = self.dev.reference()   # KinematicPlant follows the reference
        self.v_cmd = v
        self.plant.step(v, self.dt)
        return self._tuples(first + self.dev.finish(self._sensors(for_control=False)))

    def _tick_native(self) -> list:
        """:meth:`tick` in one call (host/gjx_twin_capi.cpp), the same steps as PlantTwin's
        ``step`` between the two sensor reads: the disturbance at the plant's clock, the
        encoder's next 2n normals."""
        pl = self.plant
        params, consts, v = self._fast
        ext = None
        if pl.scenario != _dist.NONE:
            ext = pl.torque = np.ascontiguousarray(pl.disturbance(self.dt), float)
        normals = 0
        if pl.noisy:
            normals = pl.normal_buffer.ctypes.data + 8 * pl.normals(2 * self.n)
        frames = self.dev.twin_period(params, consts, pl.cstate, pl.cinfo, normals, ext,
                                      self.dt, v)
        pl.steps += 1
        pl.state_changed()
        pl.voltage, pl.current = pl.cinfo[7].copy(), pl.cinfo[5].copy()
        self.v_cmd = v[:self.n].astype(float)
        return self._tuples(frames)

    def skip(self, k: int):
        self.dev.skip(k)

    # -------------------------------------------------------------- state
    @property
    def status(self) -> dict:
        return self.dev.status()

    @property
    def state(self) -> str:
        return self.dev.status()["state"]

    @property
    def t_us(self) -> int:
        return self.dev.status()["t_us"]

    @property
    def t(self) -> float:
        """Device time (s)."""
        return self.t_us * 1e-6

    @property
    def limit_clamps(self) -> int:
        """References clamped to a joint limit since boot."""
        return self.dev.status()["limit_clamps"]

    @staticmethod
    def _tuples(frames) -> list:
        """The core's own complete frames (its codec tested byte for byte) as the
        transport's (builder, args)."""
        return [(pr.telemetry_frame if tel else pr.renumber, (fr,)) for tel, fr in frames]
