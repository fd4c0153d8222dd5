"""The plant twin's two-axis fast path in native code (C++17, float64), loaded with ctypes
(no JAX): ``plant/gjx_plant.cpp``, a port of ``twin/plant.py`` ``step_info_two_axis`` (the
same sub-step sequence and laws in the same operation order, built without FMA
contraction), for the virtual device at 4 kHz, where the NumPy twin of the stabilised
design costs ~1 ms per 250 µs period.

A test-locked port, not a second truth: tests/test_native_plant.py checks it equals the
NumPy twin bit for bit over long closed-loop sequences of random targets, rests, creeps
and disturbance torques.  What it
covers (:func:`unsupported` says why not, in one line): two joints, a still base (no
base rate, no linear acceleration), either friction mode, any ``substeps`` /
``rigid_every``.  Everything outside ``step_info`` stays in the twin's Python
(twin/gimbal.py ``PlantTwin``): the disturbance scenario, the cable and cogging torque,
the encoder reading and its noise.

:class:`NativePlantTwin` is a ``PlantTwin`` whose period runs here
(``virtual-device --plant-impl native``); :func:`step_info` has the signature of
``twin.plant.step_info``.  The library is built by firmware/native.py's machinery
(``build_library``, cached by source hash); a build that cannot be made raises
:class:`~gimbal_jax.firmware.native.FirmwareBuildError` (one line)."""
from __future__ import annotations

import ctypes as C
import os

import numpy as np

from .. import GimbalJaxError
from ..components import sensors as _sensors
from ..components.xp import is_zero
from ..components.drive_substep import JointFloats, drive_params
from ..twin import plant as P
from ..twin.gimbal import PlantTwin
from . import PLANT_DIR, native

__all__ = ["PLANT_DIR", "NativePlant", "NativePlantTwin", "NativePlantUnsupported",
           "TwinConsts", "build_plant_library", "load_plant", "step_info", "unsupported"]

N = 2
#: GjxPlantJoint's fields, in order (drive_substep.DriveParams' names, and the supply)
JOINT_FIELDS = ("resistance", "back_emf", "current_limit", "torque_constant", "rotor_inertia",
                "motor_coulomb", "gear_ratio", "backlash_width", "backlash_stiffness",
                "backlash_damping", "viscous", "coulomb", "stribeck", "stribeck_velocity",
                "decay", "frac", "a_rev", "b_loss", "inv_ratio", "supply_voltage")
INFO_FIELDS = ("tau_drive", "work_abs_J", "work_pos_J", "elec_energy_J", "elec_energy_pos_J",
               "current_mean", "current_sq_mean", "voltage", "voltage_saturated",
               "current_limited")


class NativePlantUnsupported(GimbalJaxError, ValueError):
    """A plant the native port does not cover (one line: what, and what to use instead)."""


class Joint(C.Structure):
    _fields_ = [(k, C.c_double) for k in JOINT_FIELDS]


_d3 = C.c_double * 3


class PlantParams(C.Structure):
    """GjxPlantParams (plant/gjx_plant.cpp), field for field."""
    _fields_ = [("joint", Joint * N), ("origins", _d3 * N), ("axes", _d3 * N),
                ("com", _d3 * N), ("inertia", (C.c_double * 9) * N), ("mass", C.c_double * N),
                ("g_base", _d3), ("smooth", C.c_double), ("width", C.c_double),
                ("substeps", C.c_double), ("rigid_every", C.c_double)]


STATE_DOUBLES = 7 * N + 2   # q, qd, theta, omega, current, q_lo, theta_lo; t, t_lo
INFO_DOUBLES = len(INFO_FIELDS) * N

_d2 = C.c_double * N
#: GjxTwinConsts' per-joint fields (host/gjx_twin_capi.cpp), then gravity and the flags
TWIN_JOINT_FIELDS = ("counts_per_rev", "noise_counts", "eccentricity", "on_motor",
                     "decode_cpr", "decode_reduction", "cable_stiffness", "cogging_amplitude",
                     "cogging_periods", "gear_ratio")
TWIN_FLAGS = ("has_eccentricity", "noisy", "has_cable", "has_cogging", "parasitic",
              "gravity_ff")


class TwinConsts(C.Structure):
    """GjxTwinConsts (host/gjx_twin_capi.cpp), field for field: the twin's encoder, its
    decoding, the cable and cogging constants, g, and 0/1 flags."""
    _fields_ = ([(k, _d2) for k in TWIN_JOINT_FIELDS] + [("gravity", _d3)]
                + [(k, C.c_double) for k in TWIN_FLAGS])


def _state_array(s: P.PlantState, out: np.ndarray):
    """PlantState -> GjxPlantState's 16 doubles (in place)."""
    out[0:2], out[2:4], out[4:6], out[6:8] = s.q, s.qd, s.theta, s.omega
    out[8:10], out[10:12], out[12:14] = s.current, s.q_lo, s.theta_lo
    out[14], out[15] = s.t, s.t_lo


def _plant_state(x: np.ndarray, base_rotation) -> P.PlantState:
    """GjxPlantState's 16 doubles (copied) -> PlantState."""
    x = x.copy()
    t, t_lo = x[14:16].tolist()
    return P.PlantState(x[0:2], x[2:4], x[4:6], x[6:8], x[8:10], t, base_rotation,
                        x[10:12], x[12:14], t_lo)


def build_plant_library(out_dir: str | None = None) -> str:
    """The shared library of plant/gjx_plant.cpp (HOST_FLAGS: C++17, warnings as errors,
    ``-ffp-contract=off``), cached by source hash beside the core's build."""
    return native.build_library(out_dir, files=[os.path.join(PLANT_DIR, "gjx_plant.cpp")],
                                includes=(PLANT_DIR,), stem="gjxplant")


def unsupported(p) -> str | None:
    """Why the native port does not cover the plant constants ``p`` (one phrase), or None."""
    n = np.shape(p["origins"])[0]
    if n != N:
        return f"{n} joints (the native plant is the two-axis fast path)"
    if np.any(p["base_amplitude"]) or np.any(p.get("base_accel_amplitude", 0.0)):
        return "a moving base (plant.base_motion): the native plant has a still base only"
    k, r = int(p["substeps"]), min(int(p.get("rigid_every", 1)), int(p["substeps"]))
    if k < 1 or k % r:
        return f"rigid_every ({p.get('rigid_every')}) does not divide substeps ({k})"
    return None


class NativePlant:
    """One loaded build: :meth:`pack` the constants of ``p`` for a period ``dt``,
    :meth:`step` one period (the arguments and results of ``twin.plant.step_info``)."""

    def __init__(self, path: str):
        self.path = path
        lib = C.CDLL(path)
        vp, sz = C.c_void_p, C.c_size_t
        for name in ("gjx_plant_sizeof_params", "gjx_plant_sizeof_state",
                     "gjx_plant_sizeof_info"):
            getattr(lib, name).argtypes, getattr(lib, name).restype = [], sz
        lib.gjx_plant_step.argtypes = [C.c_size_t, vp, vp, vp, C.c_double, vp]
        lib.gjx_plant_step.restype = C.c_int
        lib.gjx_plant_run.argtypes = [vp, vp, vp, vp, C.c_double, C.c_int, vp]
        lib.gjx_plant_run.restype = C.c_int
        lib.gjx_plant_gravity.argtypes = [C.c_size_t, vp, vp, vp]
        lib.gjx_plant_gravity.restype = None
        assert lib.gjx_plant_sizeof_params() == C.sizeof(PlantParams), "PlantParams layout"
        assert lib.gjx_plant_sizeof_state() == 8 * STATE_DOUBLES, "state layout"
        assert lib.gjx_plant_sizeof_info() == 8 * INFO_DOUBLES, "info layout"
        self.lib = lib
        self._state = np.zeros(STATE_DOUBLES)
        self._info = np.zeros((len(INFO_FIELDS), N))
        self._u = np.zeros(N)
        self._tau = np.zeros(N)
        self._ptrs = tuple(a.ctypes.data for a in (self._state, self._u, self._tau, self._info))
        self._step = lib.gjx_plant_step
        self._q = np.zeros(N)
        self._tau_g = np.zeros(N)

    def gravity(self, c: PlantParams, q, gravity) -> np.ndarray:
        """G(q) (2,) N m against ``gravity`` (3,) m/s² in base axes (twin/gimbal.py
        ``gravity_torque``: h(q, 0) by RNEA, here the fast path's; equal to round-off)."""
        self._q[:] = q
        g = np.ascontiguousarray(gravity, float)
        self.lib.gjx_plant_gravity(C.addressof(c), self._q.ctypes.data, g.ctypes.data,
                                   self._tau_g.ctypes.data)
        return self._tau_g.copy()

    @staticmethod
    def pack(p, dt: float, base_rotation=None) -> PlantParams:
        """The C constants of ``p`` for periods of ``dt`` s: the drive constants as the twin
        computes them per period (drive_substep.drive_params on its NumPy arrays, so NumPy's
        exp/expm1 give decay and frac), the chain, g_base = R_bᵀ g.  Raises
        :class:`NativePlantUnsupported` for a plant the port does not cover."""
        why = unsupported(p)
        if why:
            raise NativePlantUnsupported(f"native plant: {why}; use --plant-impl numpy")
        n_sub = int(p["substeps"])
        h = float(dt) / n_sub
        d = drive_params(p, h, JointFloats(N))
        c = PlantParams()
        supply = np.broadcast_to(np.asarray(p["supply_voltage"], float), (N,)).tolist()
        for j in range(N):
            for k in JOINT_FIELDS[:-1]:
                setattr(c.joint[j], k, getattr(d[j], k))
            c.joint[j].supply_voltage = supply[j]
        for key in ("origins", "axes", "com", "mass"):
            a = np.asarray(p[key], float)
            dst = getattr(c, key)
            for j in range(N):
                if a.ndim == 1:
                    dst[j] = float(a[j])
                else:
                    for e in range(3):
                        dst[j][e] = float(a[j, e])
        inertia = np.reshape(np.asarray(p["inertia"], float), (N, 9))
        for j in range(N):
            for e in range(9):
                c.inertia[j][e] = float(inertia[j, e])
        Rb = np.eye(3) if base_rotation is None else np.asarray(base_rotation, float)
        g = (Rb.T @ np.asarray(p["gravity"], float)).tolist()   # P.base_gravity, still base
        for e in range(3):
            c.g_base[e] = g[e]
        c.smooth = 1.0 if d[0].smooth else 0.0
        c.width = d[0].width
        c.substeps = float(n_sub)
        c.rigid_every = float(min(int(p.get("rigid_every", 1)), n_sub))
        return c

    def step(self, c: PlantParams, state: P.PlantState, voltage, disturbance_torque, dt):
        """One period with the packed constants ``c``: (PlantState, StepInfo) as
        ``twin.plant.step_info``."""
        s = self._state
        _state_array(state, s)
        self._u[:] = voltage
        self._tau[:] = disturbance_torque
        rc = self._step(C.addressof(c), self._ptrs[0], self._ptrs[1], self._ptrs[2], dt,
                        self._ptrs[3])
        if rc != 0:
            raise ValueError(f"rigid_every ({c.rigid_every:g}) must divide substeps "
                             f"({c.substeps:g})")
        i = self._info.copy()
        return _plant_state(s, state.base_rotation), P.StepInfo(i[0], i[1], i[2], i[3], i[4], i[5], i[6], i[7], i[8] > 0.5,
                               i[9] > 0.5)


_PLANT = {}


def load_plant(path: str | None = None) -> NativePlant:
    """The loaded native plant at ``path`` (default: the host build, made now if its
    source changed; FirmwareBuildError if it cannot be)."""
    key = path or ""
    if key not in _PLANT:
        _PLANT[key] = NativePlant(path or build_plant_library())
    return _PLANT[key]


def step_info(p, state: P.PlantState, voltage, disturbance_torque, dt, library=None):
    """``twin.plant.step_info`` in native code (the constants packed on each call)."""
    plant = load_plant(library)
    return plant.step(plant.pack(p, dt, state.base_rotation), state, voltage,
                      disturbance_torque, dt)


class NativePlantTwin(PlantTwin):
    """:class:`~gimbal_jax.twin.gimbal.PlantTwin` whose periods run in the native port
    (arguments as there, plus ``library``: a build's path).  Refuses, one line
    (:class:`NativePlantUnsupported`), a plant the port does not cover.  The constants are
    packed once per period length from ``params`` as built; edit ``params`` and call
    :meth:`repack` for them to hold.

    The state lives in GjxPlantState's layout (``cstate``, 16 doubles), so that one native
    call can run a whole device period on it (host/gjx_twin_capi.cpp, firmware/virtual.py);
    :attr:`state` is its PlantState view.  Encoder noise comes from one stream of normals
    (:meth:`normals`), drawn from ``rng`` in blocks: the same draws, in the same order, as
    the NumPy twin's one (n,) draw per read."""

    #: (n,) draws taken from the generator at once
    NORMAL_BLOCK = 4096

    def __init__(self, config, q0=None, substeps: int | None = None, seed: int | None = None,
                 scenario: str = "none", scenario_seed: int = 0, library: str | None = None):
        self.cstate = np.zeros(STATE_DOUBLES)   # before PlantTwin sets the state
        self.cinfo = np.zeros((len(INFO_FIELDS), N))
        self._view = None
        self._base_rotation = None
        self._nbuf = np.zeros(0)
        self._ni = 0
        super().__init__(config, q0, substeps, seed, scenario, scenario_seed)
        why = unsupported(self.params)
        if why:
            raise NativePlantUnsupported(f"native plant: {why}; use --plant-impl numpy")
        self.native = load_plant(library)
        self._packed = {}
        # twin.plant.encoder_reading's constants, resolved once (its 4 kHz reads, twice
        # a period, spent half their time re-deciding them)
        p = self.params
        self._on_motor = p["encoder_on_motor"] > 0.5
        ecc = p.get("encoder_eccentricity")
        self._ecc = ecc if ecc is not None and np.any(ecc) else None
        self._noisy = float(np.max(p["encoder_noise_counts"])) > 0
        self._reduction = np.where(self._on_motor, p["gear_ratio"], 1.0)

    # ------------------------------------------------------------ state, noise
    @property
    def state(self) -> P.PlantState:
        """The plant state (a PlantState view of :attr:`cstate`, made when read)."""
        if self._view is None:
            self._view = _plant_state(self.cstate, self._base_rotation)
        return self._view

    @state.setter
    def state(self, s: P.PlantState):
        _state_array(s, self.cstate)
        self._base_rotation = s.base_rotation
        self._view = s

    def state_changed(self):
        """:attr:`cstate` was advanced in place (a native period): the view is stale."""
        self._view = None

    @property
    def noisy(self) -> bool:
        """Whether the encoder reads with count noise (a noise level and a seed)."""
        return self._noisy and self.rng is not None

    def normals(self, k: int) -> int:
        """Offset into :attr:`normal_buffer` of the next ``k`` standard-normal draws of the
        encoder's stream (refilled from ``rng``, leftovers first)."""
        if self._ni + k > self._nbuf.size:
            fresh = self.rng.standard_normal(max(k, self.NORMAL_BLOCK * self.n))
            self._nbuf = np.concatenate([self._nbuf[self._ni:], fresh])
            self._ni = 0
        i = self._ni
        self._ni += k
        return i

    @property
    def normal_buffer(self) -> np.ndarray:
        return self._nbuf

    def twin_consts(self, gravity_ff: bool) -> "TwinConsts":
        """The GjxTwinConsts of this twin (its encoder, the decoding, the cable and the
        cogging, g); ``gravity_ff``: the period gives the controller τ_g(q̂)."""
        p, c = self.params, TwinConsts()
        vals = {"counts_per_rev": p["encoder_counts_per_rev"],
                "noise_counts": p["encoder_noise_counts"],
                "eccentricity": 0.0 if self._ecc is None else self._ecc,
                "on_motor": self._on_motor.astype(float),
                "decode_cpr": self.decoding.counts_per_rev,
                "decode_reduction": self.decoding.reduction,
                "cable_stiffness": p.get("cable_stiffness", 0.0),
                "cogging_amplitude": p.get("cogging_amplitude", 0.0),
                "cogging_periods": p.get("cogging_periods", 0.0),
                "gear_ratio": p["gear_ratio"]}
        for k in TWIN_JOINT_FIELDS:
            getattr(c, k)[:] = [float(x) for x in
                                np.broadcast_to(np.asarray(vals[k], float), (N,))]
        c.gravity[:] = [float(x) for x in np.asarray(p["gravity"], float)]
        c.has_eccentricity = float(self._ecc is not None)
        c.noisy = float(self.noisy)
        c.has_cable = float(not is_zero(p.get("cable_stiffness", 0.0)))
        c.has_cogging = float(not is_zero(p.get("cogging_amplitude", 0.0)))
        c.parasitic = float(self._parasitic)
        c.gravity_ff = float(gravity_ff)
        return c

    def packed(self, dt: float) -> PlantParams:
        """The packed constants of a period of ``dt`` s (made once per ``dt``)."""
        c = self._packed.get(dt)
        if c is None:
            c = self._packed[dt] = self.native.pack(self.params, dt, self._base_rotation)
        return c

    def encoder(self):
        """(counts (n,) int, load angle (n,) rad): ``twin.plant.encoder_reading`` (the
        shared laws of components/sensors.py, the same operations on the same values and
        draws; tests/test_native_plant.py compares them byte for byte)."""
        p, s = self.params, self.state
        shaft = np.where(self._on_motor, s.theta, s.q)
        if self._ecc is not None:
            shaft = _sensors.eccentric_shaft(shaft, self._ecc, np)
        normals = None
        if self.noisy:
            i = self.normals(self.n)
            normals = self._nbuf[i:i + self.n]
        counts = _sensors.encoder_counts(shaft, p["encoder_counts_per_rev"],
                                         p["encoder_noise_counts"], normals, np)
        angle = _sensors.counts_to_angle(counts, p["encoder_counts_per_rev"], self._reduction,
                                         np)
        return counts.astype(np.int64), angle

    def gravity_torque(self, q) -> np.ndarray:
        """(2,) N m holding the payload against gravity at q (rad): twin/gimbal.py
        ``gravity_torque`` in native code (the stabilised controller's τ_g(q̂); the native
        firmware asks the plant for it where the plant has it)."""
        c = self._packed.get(None)
        if c is None:
            c = self._packed[None] = self.native.pack(self.params, 1.0)
            self._gravity = np.ascontiguousarray(self.params["gravity"], float)
        return self.native.gravity(c, q, self._gravity)

    def repack(self):
        """Forget the packed constants (after an edit of ``params``)."""
        self._packed = {}

    def _step_info(self, p, st, voltage, tau, dt):
        return self.native.step(self.packed(dt), st, voltage, tau, dt)


# --------------------------------------------------------------------------- cost per tick

def tick_costs(ticks: int = 2000) -> list:
    """µs per control period, in process, of the native core over each plant: the NumPy
    twin, its native port and (the plant alone) one period of each, for two_axis.yaml
    (cascaded PI, 1 kHz) and two_axis_stabilised.yaml (stabilised, tuned gains, 4 kHz):
    the mean of ``ticks`` periods after ENABLE, a HEARTBEAT every 20
    (reports/benchmarks/firmware.md's table).  Rows (device logic, plant, period µs, µs)."""
    import time

    from ..base import shipped_path
    from ..config import load_config
    from ..hil import protocol as pr
    from ..twin.gimbal import controller_gains
    from .virtual import NativeFirmware

    rows = []
    for name in ("two_axis.yaml", "two_axis_stabilised.yaml"):
        cfg = load_config(shipped_path("configs", "gimbal", name))
        kind, gains = controller_gains(cfg)
        dt = 1.0 / float(cfg.hardware.control_rate_hz)
        logic = ("native core via ctypes, stabilised (tuned gains)" if kind == "stabilised"
                 else "native core via ctypes, cascaded PI")
        stem = name[:-5]
        for cls, label in ((PlantTwin, "`PlantTwin` (NumPy)"),
                           (NativePlantTwin, "`NativePlantTwin` (C++)")):
            plant = cls(cfg, seed=0)
            fw = NativeFirmware(plant, dt=dt, controller=kind, gains=gains)
            fw.receive(pr.command(pr.ENABLE, 1))
            c0 = time.perf_counter()
            for i in range(ticks):
                if i % 20 == 0:
                    fw.receive(pr.command(pr.HEARTBEAT, 2 + i))
                fw.tick()
            us = (time.perf_counter() - c0) / ticks * 1e6
            sub = int(plant.params["substeps"])
            rows.append((logic, f"{label} ({stem}, {sub} substeps)", dt * 1e6, us))
        p = P.params_from_config(cfg)
        nat = load_plant()
        packed = nat.pack(p, dt)
        v = np.array([0.5, -0.3])
        tau = np.zeros(2)
        for label, fn in (("`twin.plant.step_info` (NumPy)", lambda s: P.step_info(p, s, v, tau, dt)),
                          ("`NativePlant.step` (C++ via ctypes)",
                           lambda s: nat.step(packed, s, v, tau, dt))):
            s = P.init(p)
            c0 = time.perf_counter()
            for _ in range(ticks):
                s, _ = fn(s)
            rows.append(("none (the plant alone)", f"{label} ({stem})", dt * 1e6,
                         (time.perf_counter() - c0) / ticks * 1e6))
    return rows


if __name__ == "__main__":   # python -m gimbal_jax.firmware.native_plant
    import os as _os
    print(f"load average {' / '.join(f'{x:.1f}' for x in _os.getloadavg())} (1 / 5 / 15 min)")
    print("| device logic | plant | period | µs per tick |\n| --- | --- | ---: | ---: |")
    for logic, plant, period, us in tick_costs():
        print(f"| {logic} | {plant} | {period:.0f} µs | {us:.0f} |")
