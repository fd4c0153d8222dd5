"""A host build of the C++ solver (``core/gjx_hybrid.hpp`` and its stages, through
``host/gjx_solver_capi.cpp``), loaded with ctypes: the structs of its C ABI, field for
field, and :class:`NativeSolver`, which drives one solver and its stages from Python
(tests/test_export_c.py compares it with gimbal_jax.runtime).  No JAX."""
from __future__ import annotations

import ctypes as C

import numpy as np

__all__ = ["Chain", "DeParams", "HybridConfig", "NativeSolver", "Pcg64", "SolveInfo",
           "Weights"]

_J = 5                                       # core/gjx_joints.hpp kMaxJoints
_f3 = C.c_float * 3


class Chain(C.Structure):
    _fields_ = [("n", C.c_uint32), ("origin", _f3 * _J), ("axis", _f3 * _J),
                ("lo", C.c_float * _J), ("hi", C.c_float * _J), ("cam", _f3), ("los", _f3),
                ("up", _f3)]


class DeParams(C.Structure):
    _fields_ = [("pop", C.c_uint32), ("generations", C.c_uint32), ("F", C.c_float),
                ("tol", C.c_float), ("CR", C.c_double), ("strategy", C.c_uint8),
                ("bound_rule", C.c_uint8), ("stall_generations", C.c_uint32),
                ("stall_tol", C.c_float)]


class Weights(C.Structure):
    _fields_ = [(k, C.c_float) for k in ("motion", "smooth", "limit", "margin", "roll")] + [
        ("inertia", C.c_float * _J), ("pure", C.c_uint8)]


class Pcg64(C.Structure):
    _fields_ = [(k, C.c_uint64) for k in ("state_hi", "state_lo", "inc_hi", "inc_lo")]


class HybridConfig(C.Structure):
    """gjx::HybridConfig (core/gjx_hybrid.hpp), field for field."""
    _fields_ = [("chain", Chain), ("fabrik_tol", C.c_float), ("fabrik_iterations", C.c_uint32),
                ("gain", C.c_float * _J), ("de", DeParams), ("weights", Weights),
                ("n_spread", C.c_uint32), ("spread", C.c_float), ("polish_steps", C.c_uint32),
                ("seed", Pcg64)]


class SolveInfo(C.Structure):
    _fields_ = [("error", C.c_float)] + [(k, C.c_uint32) for k in (
        "status", "iterations", "fabrik_iterations", "generations", "polish_steps",
        "evaluations")]


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(C.c_void_p)


def _f32(a, n=None) -> np.ndarray:
    a = np.ascontiguousarray(a, np.float32).reshape(-1)
    assert n is None or a.size == n
    return a


_SIGS = {
    "gjx_sizeof_hybrid_config": ([], C.c_size_t), "gjx_sizeof_solve_info": ([], C.c_size_t),
    "gjx_sizeof_hybrid": ([], C.c_size_t),
    "gjx_hybrid_work_bytes": ([C.c_uint32, C.c_uint32], C.c_size_t),
    "gjx_rng_raw": ([C.c_void_p, C.c_size_t, C.c_void_p], None),
    "gjx_rng_doubles": ([C.c_void_p, C.c_size_t, C.c_void_p], None),
    "gjx_rng_normals": ([C.c_void_p, C.c_size_t, C.c_void_p], None),
    "gjx_forward_ray": ([C.c_void_p] * 4, None),
    "gjx_pointing_error": ([C.c_void_p] * 3, C.c_float),
    "gjx_fabrik_run": ([C.c_void_p] * 4, C.c_uint32),
    "gjx_lm_polish": ([C.c_void_p, C.c_void_p, C.c_void_p, C.c_uint32, C.c_float, C.c_float,
                       C.c_void_p], C.c_uint32),
    "gjx_de_generation_on": ([C.c_void_p] * 8, C.c_uint32),
    "gjx_hybrid_open": ([C.c_void_p] * 3, None),
    "gjx_hybrid_reset": ([C.c_void_p], None),
    "gjx_hybrid_rng": ([C.c_void_p, C.c_void_p, C.c_int], None),
    "gjx_hybrid_trace": ([C.c_void_p, C.c_void_p, C.c_uint32], None),
    "gjx_hybrid_solve": ([C.c_void_p] * 5, C.c_uint32),
    "gjx_hybrid_seeded_population": ([C.c_void_p] * 4, None),
    "gjx_stall_run": ([C.c_void_p, C.c_uint32, C.c_float, C.c_uint32, C.c_float], C.c_uint32),
}


def load(path: str) -> C.CDLL:
    """The library at ``path`` with the solver ABI's signatures (struct sizes checked)."""
    lib = C.CDLL(path)
    for name, (args, res) in _SIGS.items():
        f = getattr(lib, name)
        f.argtypes, f.restype = args, res
    assert lib.gjx_sizeof_hybrid_config() == C.sizeof(HybridConfig), "HybridConfig layout"
    assert lib.gjx_sizeof_solve_info() == C.sizeof(SolveInfo), "SolveInfo layout"
    return lib


def rng_draws(lib, words, kind: str, count: int):
    """(draws, words after): ``kind`` raw (uint64), doubles (random()) or normals; words the
    PCG64 state (state_hi, state_lo, inc_hi, inc_lo)."""
    s = np.array(words, np.uint64)
    out = np.zeros(count, np.uint64 if kind == "raw" else np.float64)
    getattr(lib, f"gjx_rng_{kind}")(_ptr(s), count, _ptr(out))
    return out, tuple(int(w) for w in s)


class NativeSolver:
    """One ``gjx::Hybrid`` of a loaded build on ``config`` (a ctypes HybridConfig), with its
    own scratch; ``solve`` as RuntimeSolver.solve (float32 inputs and outputs)."""

    def __init__(self, lib: C.CDLL, config: HybridConfig):
        self.lib, self.config = lib, config
        self.n, self.pop = config.chain.n, config.de.pop
        self.box = C.create_string_buffer(lib.gjx_sizeof_hybrid())
        self.mem = np.zeros(lib.gjx_hybrid_work_bytes(self.n, self.pop) // 8 + 1, np.float64)
        lib.gjx_hybrid_open(self.box, C.byref(config), _ptr(self.mem))
        self._trace = None

    def reset(self) -> None:
        self.lib.gjx_hybrid_reset(self.box)

    @property
    def rng_words(self) -> tuple:
        s = np.zeros(4, np.uint64)
        self.lib.gjx_hybrid_rng(self.box, _ptr(s), 0)
        return tuple(int(w) for w in s)

    @rng_words.setter
    def rng_words(self, words) -> None:
        self.lib.gjx_hybrid_rng(self.box, _ptr(np.array(words, np.uint64)), 1)

    def trace(self, generations: int) -> None:
        """Record the population after each of at most ``generations`` generations of the
        next solves (read back by :meth:`solve`'s ``populations``)."""
        self._trace = np.zeros((generations, self.n, self.pop), np.float32)
        self.lib.gjx_hybrid_trace(self.box, _ptr(self._trace), generations)

    def solve(self, target, q_prev=None):
        """(q (n,) float32, info dict[, populations (G, n, P) when tracing])."""
        t = _f32(target, 3)
        qp = None if q_prev is None else _f32(q_prev, self.n)
        q = np.zeros(self.n, np.float32)
        info = SolveInfo()
        g = self.lib.gjx_hybrid_solve(self.box, _ptr(t), None if qp is None else _ptr(qp),
                                      _ptr(q), C.byref(info))
        d = {k: getattr(info, k) for k, _ in SolveInfo._fields_}
        if self._trace is not None:
            return q, d, self._trace[:min(g, len(self._trace))].copy()
        return q, d

    def seeded_population(self, q_prev, q_seed) -> np.ndarray:
        x = np.zeros((self.n, self.pop), np.float32)
        self.lib.gjx_hybrid_seeded_population(self.box, _ptr(_f32(q_prev, self.n)),
                                              _ptr(_f32(q_seed, self.n)), _ptr(x))
        return x

    # ---- the stages on this solver's config
    def forward_ray(self, q):
        cam, los = np.zeros(3, np.float32), np.zeros(3, np.float32)
        self.lib.gjx_forward_ray(C.byref(self.config), _ptr(_f32(q, self.n)), _ptr(cam),
                                 _ptr(los))
        return cam, los

    def fabrik(self, target, q0):
        """(q, error, sweeps) of the FABRIK stage from q0."""
        q, err = _f32(q0, self.n).copy(), np.zeros(1, np.float32)
        it = self.lib.gjx_fabrik_run(C.byref(self.config), _ptr(_f32(target, 3)), _ptr(q),
                                     _ptr(err))
        return q, float(err[0]), int(it)

    def polish(self, target, q0, steps: int, floor: float = 0.0, tol: float = 0.0):
        """(q, error, steps to tol) of the LM polish from q0."""
        q, err = _f32(q0, self.n).copy(), np.full(1, -1.0, np.float32)
        k = self.lib.gjx_lm_polish(C.byref(self.config), _ptr(_f32(target, 3)), _ptr(q), steps,
                                   floor, tol, _ptr(err))
        return q, float(err[0]), int(k)

    def de_generation(self, target, q_prev, x0, u):
        """(x1 (n, P), f1, e1, best) of one generation from x0 on the uniforms u (4+2n, P)."""
        x = np.ascontiguousarray(x0, np.float32).copy()
        f, e = np.zeros(self.pop, np.float32), np.zeros(self.pop, np.float32)
        uu = np.ascontiguousarray(u, np.float64)
        b = self.lib.gjx_de_generation_on(C.byref(self.config), _ptr(_f32(target, 3)),
                                          _ptr(_f32(q_prev, self.n)), _ptr(x), _ptr(f),
                                          _ptr(e), _ptr(uu), _ptr(self.mem))
        return x, f, e, int(b)
