"""The host build of the firmware core, loaded with ctypes (no JAX): build it
(:func:`build_library`, cached by source hash), and drive its codec, controllers and
device state machine from Python (:class:`NativeCore`, :class:`NativeDevice`).  The
tests compare it with gimbal_jax.hil; ``virtual-device --firmware native`` serves
:class:`NativeDevice` (through firmware/virtual.py ``NativeFirmware``) in place of
:class:`gimbal_jax.hil.device.Firmware`.  A build that cannot be made raises
:class:`FirmwareBuildError` (one line: what is missing or the compiler's first error)."""
from __future__ import annotations

import ctypes as C
import os
import shutil
import subprocess
import tempfile

import numpy as np

from .. import GimbalJaxError
from . import CORE_DIR, HOST_DIR, HOST_FLAGS, PLANT_DIR, TEST_DIR, source_hash, sources

__all__ = ["Config", "Sensors", "NativeCore", "NativeDevice", "FirmwareBuildError",
           "build_library", "compiler"]

MAX_JOINTS = 5
PI_GAINS = ("kp_pos", "ki_pos", "kp_vel", "ki_vel", "k_ff", "k_emf", "vel_filter_hz",
            "omega_max", "v_max")
STAB_GAINS = ("kp_pos", "ki_pos", "k_ff", "kp_rate", "ki_rate", "k_acc", "dob_hz", "k_grav",
              "k_fric", "inertia_n", "coulomb_n", "viscous_n", "fric_width", "ref_hz",
              "accel_max", "omega_max", "v_max")
STATES = ("off", "enabled", "hold", "faulted")  # gimbal_jax.hil.device's names, by code


class FirmwareBuildError(GimbalJaxError, RuntimeError):
    """The host build of the core cannot be made: no C++ compiler, or it failed."""


def compiler_name() -> str:
    """The compiler asked for: ``$CXX``, else ``g++``."""
    return os.environ.get("CXX") or "g++"


def compiler() -> str | None:
    """The path of :func:`compiler_name` on PATH (or as given), None if there is none."""
    return shutil.which(compiler_name())


def build_library(out_dir: str | None = None, *, files: list | None = None,
                  includes: tuple = (), stem: str = "gjx") -> str:
    """A shared library (HOST_FLAGS) built into ``out_dir`` (default: a per-user cache
    folder) unless a build of the same sources is there: by default the core + its C ABI;
    ``files`` (with ``-I`` folders ``includes``) builds those instead (the exported
    solver's tree, tests/test_export_c.py), keyed by their contents and the headers of
    ``includes``.  Raises :class:`FirmwareBuildError` without a compiler or when the
    compile fails."""
    cxx = compiler()
    if cxx is None:
        name = compiler_name()
        raise FirmwareBuildError(
            f"no C++ compiler {name!r} to build the firmware core (install g++, Debian "
            f"package g++, or set CXX to a C++17 compiler)")
    flags = HOST_FLAGS + ("-fPIC", "-shared")
    if files is None:
        key = source_hash(" ".join((cxx,) + flags).encode())
        files = [*sources(CORE_DIR), os.path.join(TEST_DIR, "gjx_describe.cpp"),
                 *sources(HOST_DIR), os.path.join(PLANT_DIR, "gjx_plant.cpp")]
        includes = (CORE_DIR, TEST_DIR, HOST_DIR, PLANT_DIR)
    else:
        key = _files_hash([*files, *(os.path.join(d, f) for d in includes
                                       for f in sorted(os.listdir(d)) if f.endswith(".hpp"))],
                          " ".join((cxx,) + flags + tuple(includes)).encode())
    out_dir = out_dir or os.path.join(tempfile.gettempdir(), f"gjx-firmware-{os.getuid()}")
    os.makedirs(out_dir, exist_ok=True)
    lib = os.path.join(out_dir, f"lib{stem}-{key}.so")
    if not os.path.exists(lib):
        tmp = lib + f".{os.getpid()}.tmp"
        cmd = [cxx, *flags, *(a for d in includes for a in ("-I", d)), *files, "-o", tmp]
        try:
            r = subprocess.run(cmd, capture_output=True, text=True)
        except OSError as e:
            raise FirmwareBuildError(f"{cxx}: cannot run ({e.strerror})") from None
        if r.returncode != 0:
            if os.path.exists(tmp):
                os.unlink(tmp)
            first = next((ln for ln in r.stderr.splitlines() if "error" in ln),
                         (r.stderr.strip().splitlines() or ["no message"])[0])
            raise FirmwareBuildError(f"building the firmware core with {cxx} failed "
                                     f"(status {r.returncode}): {first.strip()}")
        os.replace(tmp, lib)
    return lib


def _files_hash(paths, extra: bytes) -> str:
    """sha256 (16 hex) of ``extra`` and each file's name and bytes."""
    import hashlib
    h = hashlib.sha256(extra)
    for p in paths:
        h.update(os.path.basename(p).encode())
        with open(p, "rb") as f:
            h.update(f.read())
    return h.hexdigest()[:16]


_f5 = C.c_float * MAX_JOINTS


class PiGains(C.Structure):
    _fields_ = [(k, C.c_float) for k in PI_GAINS]


class StabGains(C.Structure):
    _fields_ = [(k, C.c_float) for k in STAB_GAINS]


class Config(C.Structure):
    """gjx::DeviceConfig (core/gjx_device.hpp), field for field."""
    _fields_ = [("n", C.c_uint8), ("controller", C.c_uint8), ("has_gyro", C.c_uint8),
                ("stall_check", C.c_uint8), ("period_us", C.c_uint32),
                ("watchdog_hold_us", C.c_uint32), ("watchdog_disable_us", C.c_uint32),
                ("extrapolate_us", C.c_uint32), ("inter_byte_timeout_us", C.c_uint32),
                ("encoder_stall_us", C.c_uint32), ("clock_scale", C.c_float),
                ("firmware_id", C.c_char * 8),
                ("counts_per_rev", _f5), ("reduction", _f5), ("limit_lo", _f5),
                ("limit_hi", _f5), ("gear_ratio", _f5), ("resistance", _f5),
                ("torque_constant", _f5), ("back_emf", _f5),
                ("pi", PiGains * MAX_JOINTS), ("stab", StabGains * MAX_JOINTS)]


class Sensors(C.Structure):
    _fields_ = [("counts", C.c_int32 * MAX_JOINTS), ("rate", _f5), ("current", _f5),
                ("tau_grav", _f5)]


def sensors(counts, rate=None, current=None, tau_grav=None) -> Sensors:
    """gjx::Sensors of (n,) counts and, each optional (0), rate rad/s, current A and the
    gravity torque N m (rounded to float32 as ctypes rounds a float): filled as one
    array, the struct's four rows of MAX_JOINTS (a field-by-field fill cost ~4x more,
    twice a period at 4 kHz)."""
    buf = np.zeros((4, MAX_JOINTS), np.float32)
    n = len(counts)
    buf[0].view(np.int32)[:n] = np.asarray(counts, np.int64)
    for row, a in ((1, rate), (2, current), (3, tau_grav)):
        if a is not None:
            buf[row, :n] = np.asarray(a, np.float64)[:n]
    return Sensors.from_buffer_copy(buf)


def _sig(lib):
    vp, sz, u8p, fp = C.c_void_p, C.c_size_t, C.c_char_p, C.POINTER(C.c_float)
    sigs = {
        "gjx_sizeof_decoder": ([], sz), "gjx_sizeof_device": ([], sz),
        "gjx_sizeof_config": ([], sz), "gjx_sizeof_sensors": ([], sz),
        "gjx_crc8": ([u8p, sz], C.c_uint8), "gjx_crc16": ([u8p, sz], C.c_uint16),
        "gjx_encode_frame": ([C.c_uint8, C.c_uint16, u8p, sz, vp], sz),
        "gjx_decoder_init": ([vp, C.c_uint8, C.c_uint32], None),
        "gjx_decoder_feed": ([vp, u8p, sz, C.c_uint32, vp, sz], sz),
        "gjx_decoder_expire": ([vp, C.c_uint32, vp, sz], sz),
        "gjx_decoder_stats": ([vp, vp], None),
        "gjx_frame_roundtrip": ([u8p, sz, vp, vp, sz], sz),
        "gjx_pi_run": ([vp, C.c_float, C.c_float, C.c_float, vp, sz, vp, vp, vp], None),
        "gjx_stab_run": ([vp, C.c_float, vp, vp, sz, vp, vp, vp], None),
        "gjx_extrapolate": ([C.c_float, C.c_float, C.c_float, C.c_float, fp, fp], None),
        "gjx_device_boot": ([vp, vp, C.c_uint32, vp, vp, sz], sz),
        "gjx_device_receive": ([vp, u8p, sz, vp, sz], sz),
        "gjx_device_control": ([vp, vp, vp, vp, sz], sz),
        "gjx_device_finish": ([vp, vp, vp, sz], sz),
        "gjx_device_skip": ([vp, C.c_uint32], None),
        "gjx_device_reference": ([vp, vp], None),
        "gjx_device_set_test_hook": ([vp, vp, vp], None),
        "gjx_device_set_solver": ([vp, vp], None),
        "gjx_device_ik_stats": ([vp, vp], None),
        "gjx_device_status": ([vp, vp], None),
        "gjx_device_decoder_stats": ([vp, vp], None),
        "gjx_sizeof_twin_consts": ([], sz),
        "gjx_twin_period": ([vp, vp, vp, vp, vp, vp, vp, C.c_double, vp, vp, sz], sz),
    }
    for name, (args, res) in sigs.items():
        f = getattr(lib, name)
        f.argtypes, f.restype = args, res
    return lib


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(C.c_void_p)


class NativeCore:
    """The codec and the controllers of one loaded build."""

    def __init__(self, path: str):
        self.path = path
        self.lib = _sig(C.CDLL(path))
        assert self.lib.gjx_sizeof_config() == C.sizeof(Config), "Config layout differs"
        assert self.lib.gjx_sizeof_sensors() == C.sizeof(Sensors), "Sensors layout differs"
        self._buf = C.create_string_buffer(1 << 16)

    # ------------------------------------------------------------ codec
    def crc8(self, b: bytes) -> int:
        return self.lib.gjx_crc8(b, len(b))

    def crc16(self, b: bytes) -> int:
        return self.lib.gjx_crc16(b, len(b))

    def encode_frame(self, msg_id: int, seq: int, payload: bytes) -> bytes:
        out = C.create_string_buffer(200)
        k = self.lib.gjx_encode_frame(msg_id, seq & 0xFFFF, payload, len(payload), out)
        return out.raw[:k]

    def roundtrip(self, frame: bytes):
        """(description, re-encoded bytes) of one frame; (None, b'') if it does not decode."""
        out, desc = C.create_string_buffer(200), C.create_string_buffer(4096)
        k = self.lib.gjx_frame_roundtrip(frame, len(frame), out, desc, 4096)
        return (desc.value.decode() if k else None), out.raw[:k]

    def decoder(self, version: int = 2, timeout_us: int = 5000) -> "NativeDecoder":
        return NativeDecoder(self, version, timeout_us)

    # ------------------------------------------------------------ controllers
    def pi_run(self, gains: np.ndarray, dt, gear_ratio, back_emf, state, inputs, state_in=None):
        """gains (9,), state (4,), inputs (T, 3) [q_meas, q_ref, omega_ff] float32 ->
        (T, 6) [v, saturated, q_prev, omega_hat, int_pos, int_vel], final state."""
        g = np.ascontiguousarray(gains, np.float32)
        s = np.array(state, np.float32)
        x = np.ascontiguousarray(inputs, np.float32)
        si = None if state_in is None else np.ascontiguousarray(state_in, np.float32)
        out = np.zeros((x.shape[0], 6), np.float32)
        self.lib.gjx_pi_run(_ptr(g), dt, gear_ratio, back_emf, _ptr(s), x.shape[0], _ptr(x),
                            None if si is None else _ptr(si), _ptr(out))
        return out, s

    def stab_run(self, gains, dt, motor, state, inputs, state_in=None):
        """gains (17,), motor (4,) [N, R, k_t, k_e], state (7,), inputs (T, 6) [q, w, q_r,
        qd_r, qdd_r, tau_grav] -> (T, 9) [v, saturated, state (7)], final state."""
        g = np.ascontiguousarray(gains, np.float32)
        m = np.ascontiguousarray(motor, np.float32)
        s = np.array(state, np.float32)
        x = np.ascontiguousarray(inputs, np.float32)
        si = None if state_in is None else np.ascontiguousarray(state_in, np.float32)
        out = np.zeros((x.shape[0], 9), np.float32)
        self.lib.gjx_stab_run(_ptr(g), dt, _ptr(m), _ptr(s), x.shape[0], _ptr(x),
                              None if si is None else _ptr(si), _ptr(out))
        return out, s

    def extrapolate(self, q, qd, age_s, horizon_s):
        a, b = C.c_float(), C.c_float()
        self.lib.gjx_extrapolate(q, qd, age_s, horizon_s, C.byref(a), C.byref(b))
        return a.value, b.value


def _records(raw: bytes, head: int):
    """Records of the C ABI's output buffers: decoder frames (head 4) or device frames (3)."""
    out, i = [], 0
    while i < len(raw):
        if head == 4:
            mid, seq, n = raw[i], raw[i + 1] | raw[i + 2] << 8, raw[i + 3]
            out.append((mid, seq, bytes(raw[i + 4:i + 4 + n])))
        else:
            tel, n = raw[i], raw[i + 1] | raw[i + 2] << 8
            out.append((bool(tel), bytes(raw[i + 3:i + 3 + n])))
        i += head + n
    return out


TEST_HOOK = C.CFUNCTYPE(C.c_bool, C.c_uint8, C.c_uint16, C.c_uint16, C.c_void_p)

STAT_NAMES = ("frames", "crc_errors", "header_errors", "bad_headers", "resyncs",
              "garbage_bytes", "timeouts", "foreign_version")


class NativeDecoder:
    def __init__(self, core: NativeCore, version: int, timeout_us: int):
        self.core = core
        self.mem = C.create_string_buffer(core.lib.gjx_sizeof_decoder())
        core.lib.gjx_decoder_init(self.mem, version, timeout_us)

    def _take(self, k):
        assert k <= len(self.core._buf), "output buffer too small"
        return _records(C.string_at(self.core._buf, k), 4)   # k bytes, not the 64 KiB buffer

    def feed(self, data: bytes, now_us: int):
        return self._take(self.core.lib.gjx_decoder_feed(self.mem, data, len(data),
                                                         now_us & 0xFFFFFFFF, self.core._buf,
                                                         len(self.core._buf)))

    def expire(self, now_us: int):
        return self._take(self.core.lib.gjx_decoder_expire(self.mem, now_us & 0xFFFFFFFF,
                                                           self.core._buf,
                                                           len(self.core._buf)))

    def stats(self) -> dict:
        a = np.zeros(8, np.int64)
        self.core.lib.gjx_decoder_stats(self.mem, _ptr(a))
        return dict(zip(STAT_NAMES, (int(x) for x in a)))


class NativeDevice:
    """One gjx::Device: boot / receive / control / finish / skip; frames out as
    (is_telemetry, bytes)."""

    def __init__(self, core: NativeCore, config: Config, boot_id: int, first: Sensors):
        self.core = core
        self.mem = C.create_string_buffer(core.lib.gjx_sizeof_device())
        self.config = config
        self.n = config.n
        self.boot_frames = self._take(core.lib.gjx_device_boot(
            self.mem, C.byref(config), boot_id, C.byref(first), core._buf, len(core._buf)))

    def _take(self, k):
        assert k <= len(self.core._buf), "output buffer too small"
        return _records(C.string_at(self.core._buf, k), 3)   # k bytes, not the 64 KiB buffer

    def receive(self, data: bytes):
        return self._take(self.core.lib.gjx_device_receive(self.mem, data, len(data),
                                                           self.core._buf,
                                                           len(self.core._buf)))

    def control(self, s: Sensors):
        v = np.zeros(MAX_JOINTS, np.float32)
        fr = self._take(self.core.lib.gjx_device_control(self.mem, C.byref(s), _ptr(v),
                                                         self.core._buf, len(self.core._buf)))
        return v[:self.n].copy(), fr

    def finish(self, s: Sensors):
        return self._take(self.core.lib.gjx_device_finish(self.mem, C.byref(s), self.core._buf,
                                                          len(self.core._buf)))

    def skip(self, k: int):
        self.core.lib.gjx_device_skip(self.mem, k)

    def twin_period(self, params, consts, state, info, normals, tau_ext, dt: float, v):
        """One whole period over the plant twin's fast path in one call
        (host/gjx_twin_capi.cpp): ``params`` / ``consts`` the packed PlantParams and
        TwinConsts (ctypes structures), ``state`` (16,) and ``info`` (10, 2) float64 arrays
        advanced in place, ``normals`` the address of 2n draws (0: none), ``tau_ext`` (n,)
        N m or None, ``v`` (MAX_JOINTS,) float32 receives the command.  Frames as
        :meth:`control` + :meth:`finish`."""
        k = self.core.lib.gjx_twin_period(
            self.mem, C.addressof(params), C.addressof(consts), state.ctypes.data,
            info.ctypes.data, normals or None,
            None if tau_ext is None else tau_ext.ctypes.data, dt, v.ctypes.data,
            self.core._buf, len(self.core._buf))
        if k == C.c_size_t(-1).value:
            raise ValueError("the plant refused the period (rigid_every does not divide "
                             "substeps)")
        return self._take(k)

    def set_test_hook(self, hook):
        """``hook(mode, duration_ms, argument) -> bool`` plays TEST_MODE (None: not offered)."""
        if hook is None:
            self._hook = None
            self.core.lib.gjx_device_set_test_hook(self.mem, None, None)
            return
        self._hook = TEST_HOOK(lambda m, d, a, _ctx: bool(hook(m, d, a)))
        self.core.lib.gjx_device_set_test_hook(self.mem, C.cast(self._hook, C.c_void_p), None)

    def set_solver(self, solver):
        """On-board IK (SET_TARGET) with ``solver``, a
        :class:`~gimbal_jax.firmware.native_solver.NativeSolver` of this build (kept
        alive here); None: SET_TARGET not offered."""
        self._solver = solver
        self.core.lib.gjx_device_set_solver(self.mem, None if solver is None else solver.box)

    def ik_stats(self) -> dict:
        """solves (two per SET_TARGET applied) and not_solved (NACK_NOT_SOLVED)."""
        a = np.zeros(2, np.int64)
        self.core.lib.gjx_device_ik_stats(self.mem, _ptr(a))
        return {"solves": int(a[0]), "not_solved": int(a[1])}

    def reference(self) -> np.ndarray:
        """The clamped reference of the last control() (rad)."""
        a = np.zeros(MAX_JOINTS, np.float32)
        self.core.lib.gjx_device_reference(self.mem, _ptr(a))
        return a[:self.n].astype(float)

    @property
    def live_config(self) -> Config:
        """The device's own copy of its config (the C ABI's box starts with it): writing a
        field (clock_scale) changes what the device uses from then on."""
        return Config.from_buffer(self.mem)

    def decoder_stats(self) -> dict:
        """The counters of the device's own frame decoder (protocol.FrameDecoder's names)."""
        a = np.zeros(8, np.int64)
        self.core.lib.gjx_device_decoder_stats(self.mem, _ptr(a))
        return dict(zip(STAT_NAMES, (int(x) for x in a)))

    def status(self) -> dict:
        a = np.zeros(6, np.int64)
        self.core.lib.gjx_device_status(self.mem, _ptr(a))
        return {"state": STATES[a[0]], "fault": int(a[1]), "flags": int(a[2]),
                "t_us": int(a[3]), "boot_id": int(a[4]), "limit_clamps": int(a[5])}
