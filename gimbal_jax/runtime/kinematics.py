"""NumPy twin of :func:`gimbal_jax.model.geometry.forward` (no JAX).

Same equations: T = Π_i Trans(origin_i) · Rot(axis_i, q_i), Rodrigues rotation;
the chain is a dict of NumPy arrays with the keys of
:class:`~gimbal_jax.model.chain.Chain` (``origins`` (n, 3), ``axes`` (n, 3),
``cam_origin`` (3,), ``cam_los`` (3,), …), as ``chain_to_numpy`` exports it.
"""
from __future__ import annotations

from typing import Mapping, NamedTuple

import numpy as np

__all__ = ["FastChain", "Pose", "angle3", "angle_between", "chain_arrays_from_config", "forward",
           "los_jacobian", "los_residual", "norm3", "pointing_error", "population_angle",
           "rotation"]


def rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix (3, 3) about unit ``axis`` (3,) by ``angle`` rad (Rodrigues)."""
    x, y, z = axis
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.array([
        [c + x * x * C, x * y * C - z * s, x * z * C + y * s],
        [y * x * C + z * s, c + y * y * C, y * z * C - x * s],
        [z * x * C - y * s, z * y * C + x * s, c + z * z * C],
    ])


class Pose(NamedTuple):
    """joint_positions (n, 3) m; joint_rotations (n, 3, 3); camera (3,) m;
    los (3,) unit; rotation (3, 3) camera (last joint) frame — all base frame."""

    joint_positions: np.ndarray
    joint_rotations: np.ndarray
    camera: np.ndarray
    los: np.ndarray
    rotation: np.ndarray


def forward(chain: Mapping[str, np.ndarray], q: np.ndarray) -> Pose:
    """Forward kinematics: T = Π_i Trans(origin_i) · Rot(axis_i, q_i).  q: (n,) rad."""
    origins, axes = chain["origins"], chain["axes"]
    n = origins.shape[0]
    R = np.eye(3)
    p = np.zeros(3)
    positions = np.empty((n, 3))
    rotations = np.empty((n, 3, 3))
    for i in range(n):
        p = p + R @ origins[i]
        R = R @ rotation(axes[i], q[i])
        positions[i] = p
        rotations[i] = R
    camera = p + R @ chain["cam_origin"]
    return Pose(positions, rotations, camera, R @ chain["cam_los"], R)


def chain_arrays_from_config(gimbal) -> dict[str, np.ndarray]:
    """The chain dict (float64) from a validated ``Gimbal`` config section."""
    return {
        "origins": np.array([j.origin for j in gimbal.joints], dtype=np.float64),
        "axes": np.array([j.axis for j in gimbal.joints], dtype=np.float64),
        "limits": np.radians(np.array([j.limits_deg for j in gimbal.joints], dtype=np.float64)),
        "cam_origin": np.array(gimbal.camera.origin, dtype=np.float64),
        "cam_los": np.array(gimbal.camera.los, dtype=np.float64),
        "cam_up": np.array(gimbal.camera.up, dtype=np.float64),
    }


# --------------------------------------------------------------------------- additions
# (issue 7) pointing error, LOS residual and its Jacobian, and two fast paths of the
# same forward kinematics for the exported solver: scalar ``math`` for one
# configuration (small NumPy calls cost ~1 µs each, a float multiply ~30 ns) and
# a vectorised form for a population laid out joint-major, (n, P).

import math  # noqa: E402


def angle_between(a: np.ndarray, b: np.ndarray) -> float:
    """Angle (rad) between 3-vectors a and b: atan2(|a×b|, a·b), exact near 0."""
    return float(np.arctan2(np.linalg.norm(np.cross(a, b)), np.dot(a, b)))


def pointing_error(chain: Mapping[str, np.ndarray], q: np.ndarray, target: np.ndarray) -> float:
    """Angle (rad) between the LOS and the camera→target vector; target (3,) m."""
    pose = forward(chain, q)
    return angle_between(pose.los, np.asarray(target, np.float64) - pose.camera)


def los_residual(chain: Mapping[str, np.ndarray], q: np.ndarray, target: np.ndarray) -> np.ndarray:
    """r(q) = LOS(q) − (T − C(q)) / |T − C(q)|, (3,); |r| ≈ the pointing error."""
    pose = forward(chain, q)
    d = np.asarray(target, np.float64) - pose.camera
    return pose.los - d / max(float(np.linalg.norm(d)), 1e-30)


def los_jacobian(chain: Mapping[str, np.ndarray], q: np.ndarray, target: np.ndarray) -> np.ndarray:
    """d r / d q, (3, n), analytic: with ω_j the world axis of joint j, P_j its origin,
    u = d/|d|:  ∂LOS/∂q_j = ω_j × LOS,  ∂C/∂q_j = ω_j × (C − P_j),
    ∂r/∂q_j = ω_j × LOS + (I − u uᵀ)(ω_j × (C − P_j)) / |d|."""
    pose = forward(chain, q)
    d = np.asarray(target, np.float64) - pose.camera
    dist = max(float(np.linalg.norm(d)), 1e-30)
    u = d / dist
    omega = np.einsum("nij,nj->ni", pose.joint_rotations, chain["axes"])
    J = np.empty((3, omega.shape[0]))
    for j, w in enumerate(omega):
        dc = np.cross(w, pose.camera - pose.joint_positions[j])
        J[:, j] = np.cross(w, pose.los) + (dc - u * np.dot(u, dc)) / dist
    return J


def _rotation_factors(axes) -> list:
    """Per joint (P, Q, K) with Rot(a, q) = P + cos q · Q + sin q · K: P = a aᵀ, Q = I − P,
    K = [a]× (Rodrigues, split by the trigonometric factor)."""
    out = []
    for a in np.asarray(axes, np.float64):
        P = np.outer(a, a)
        K = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
        out.append((P, np.eye(3) - P, K))
    return out


def _rot9(a, c, s):
    """Rodrigues R = cI + s[a]× + (1 − c) a aᵀ as a row-major 9-tuple of floats."""
    x, y, z = a
    C = 1.0 - c
    return (c + x * x * C, x * y * C - z * s, x * z * C + y * s,
            y * x * C + z * s, c + y * y * C, y * z * C - x * s,
            z * x * C - y * s, z * y * C + x * s, c + z * z * C)


def _mm9(A, B):
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = A
    b0, b1, b2, b3, b4, b5, b6, b7, b8 = B
    return (a0 * b0 + a1 * b3 + a2 * b6, a0 * b1 + a1 * b4 + a2 * b7, a0 * b2 + a1 * b5 + a2 * b8,
            a3 * b0 + a4 * b3 + a5 * b6, a3 * b1 + a4 * b4 + a5 * b7, a3 * b2 + a4 * b5 + a5 * b8,
            a6 * b0 + a7 * b3 + a8 * b6, a6 * b1 + a7 * b4 + a8 * b7, a6 * b2 + a7 * b5 + a8 * b8)


def _mv9(A, v):
    x, y, z = v
    return (A[0] * x + A[1] * y + A[2] * z, A[3] * x + A[4] * y + A[5] * z,
            A[6] * x + A[7] * y + A[8] * z)


def norm3(v) -> float:
    """|v| of a 3-tuple; ``math.hypot`` cannot overflow for huge components."""
    return math.hypot(v[0], v[1], v[2])


def angle3(a, b) -> float:
    """atan2(|a×b|, a·b) for 3-tuples (scalar twin of :func:`angle_between`)."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    return math.atan2(math.hypot(cx, cy, cz), a[0] * b[0] + a[1] * b[1] + a[2] * b[2])


class FastChain:
    """The chain of a ``forward`` dict, precomputed for the solver's inner loops.

    Same equations as :func:`forward` (T = Π Trans(o_i) Rot(a_i, q_i)); tested
    equal to it.  Scalar methods take q as a sequence of n floats (rad) and
    return tuples; population methods take x (n, P) rad and return (3, P) arrays.
    """

    def __init__(self, chain: Mapping[str, np.ndarray]):
        as_t = lambda v: tuple(float(c) for c in np.asarray(v, np.float64))
        self.n = int(np.asarray(chain["origins"]).shape[0])
        self.origins = [as_t(o) for o in chain["origins"]]
        self.axes = [as_t(a) for a in chain["axes"]]
        lim = np.asarray(chain["limits"], np.float64)
        self.lo = [float(v) for v in lim[:, 0]]
        self.hi = [float(v) for v in lim[:, 1]]
        self.cam = as_t(chain["cam_origin"])
        self.los = as_t(chain["cam_los"])
        self.up = as_t(chain.get("cam_up", (0.0, 0.0, 1.0)))
        self.lo_col = lim[:, :1].copy()
        self.hi_col = lim[:, 1:].copy()
        self._beta_buf = {}
        self._expand(chain)
        self._compile_scalar(chain)

    # ---- scalar (one configuration)
    def frames(self, q):
        """(joint positions [n × 3-tuple], rotations [n × 9-tuple], camera, los)."""
        R = None
        p = None
        pos, rots = [], []
        for i in range(self.n):
            o = self.origins[i]
            if p is None:
                p = o
            else:
                ro = _mv9(R, o)
                p = (p[0] + ro[0], p[1] + ro[1], p[2] + ro[2])
            qi = q[i]
            Ri = _rot9(self.axes[i], math.cos(qi), math.sin(qi))
            R = Ri if R is None else _mm9(R, Ri)
            pos.append(p)
            rots.append(R)
        rc = _mv9(R, self.cam)
        camera = (p[0] + rc[0], p[1] + rc[1], p[2] + rc[2])
        return pos, rots, camera, _mv9(R, self.los)

    def ray(self, q):
        """(camera centre, unit LOS) as 3-tuples, base frame."""
        r = self._ray_fn(q)
        return r[0:3], r[3:6]

    def error(self, q, target) -> float:
        """Pointing error (rad) of q for target (3-tuple, m)."""
        return self._err_fn(q, target[0], target[1], target[2])

    def ray_jacobian(self, q):
        """(camera, LOS, [∂camera/∂q_j], [∂LOS/∂q_j]) as 3-tuples, closed form."""
        r = self._jac_fn(q)
        n = self.n
        return (r[0:3], r[3:6], [r[6 + 3 * j:9 + 3 * j] for j in range(n)],
                [r[6 + 3 * (n + j):9 + 3 * (n + j)] for j in range(n)])

    def joint_frames(self, q):
        """(joint positions [n × 3-tuple], world joint axes ω_j [n × 3-tuple], camera,
        LOS), closed form: what FABRIK needs of :meth:`frames`."""
        r = self._fab_fn(q)
        n = self.n
        return ([r[3 * j:3 * j + 3] for j in range(n)],
                [r[3 * (n + j):3 * (n + j) + 3] for j in range(n)],
                r[6 * n:6 * n + 3], r[6 * n + 3:6 * n + 6])

    # ---- closed form on floats, generated from the trigonometric-polynomial form
    def _compile_scalar(self, chain) -> None:
        """Scalar closed-form kinematics: every output (camera, LOS, joint positions,
        world axes and their derivatives) is Σ_b w_b φ_b(q) over the products
        φ_b = Π_i β_{b_i}(q_i), β = (1, cos, sin) (:meth:`_expand`); only the non-zero
        w_b are kept, and the sums are written out as Python float arithmetic once
        per chain (a two-axis gimbal's LOS is a handful of products of cos and sin)."""
        import itertools

        n = self.n
        G = _rotation_factors(chain["axes"])
        origins = np.asarray(chain["origins"], np.float64)
        axes = np.asarray(chain["axes"], np.float64)
        combos = list(itertools.product(range(3), repeat=n))
        npos = np.zeros((n, 3, len(combos)))
        nax = np.zeros((n, 3, len(combos)))
        for col, b in enumerate(combos):
            M = np.eye(3)
            acc = np.zeros(3)
            for k in range(n):
                if all(bj == 0 for bj in b[k:]):
                    acc = acc + M @ origins[k]
                    npos[k, :, col] = acc
                    nax[k, :, col] = M @ axes[k]
                M = M @ G[k][b[k]]
        W6 = self._W[0:6]

        def term(b, d=None):
            """(factor names, sign) of ∂φ_b/∂q_d (d None: φ_b), or None if it is 0."""
            f, sign = [], 1.0
            for i, bi in enumerate(b):
                if i == d:
                    if bi == 0:
                        return None
                    if bi == 1:
                        f.append(f"s{i}")
                        sign = -sign
                    else:
                        f.append(f"c{i}")
                elif bi == 1:
                    f.append(f"c{i}")
                elif bi == 2:
                    f.append(f"s{i}")
            return f, sign

        def expr(row, d=None):
            parts = []
            for col, w in enumerate(row):
                if w == 0.0:
                    continue
                t = term(combos[col], d)
                if t is None:
                    continue
                f, sign = t
                coef = float(w) * sign
                parts.append("*".join([repr(coef)] + f))
            return " + ".join(parts) if parts else "0.0"

        head = ["def _f(q, *t):"] + [f"    q{i} = q[{i}]" for i in range(n)] + \
               [f"    c{i} = _cos(q{i}); s{i} = _sin(q{i})" for i in range(n)]
        ray = [expr(W6[r]) for r in range(6)]
        src_ray = "\n".join(head + [f"    return ({', '.join(ray)},)"])
        src_err = "\n".join(head + [f"    cx = {ray[0]}", f"    cy = {ray[1]}",
                                     f"    cz = {ray[2]}", f"    lx = {ray[3]}",
                                     f"    ly = {ray[4]}", f"    lz = {ray[5]}",
                                     "    dx = t[0] - cx; dy = t[1] - cy; dz = t[2] - cz",
                                     "    return _atan2(_hypot(ly * dz - lz * dy, lz * dx - lx * dz,"
                                     " lx * dy - ly * dx), lx * dx + ly * dy + lz * dz)"])
        jac = ray + [expr(W6[r], d) for d in range(n) for r in range(3)] + \
            [expr(W6[r], d) for d in range(n) for r in range(3, 6)]
        src_jac = "\n".join(head + [f"    return ({', '.join(jac)},)"])
        fab = [expr(npos[k, r]) for k in range(n) for r in range(3)] + \
            [expr(nax[k, r]) for k in range(n) for r in range(3)] + ray
        src_fab = "\n".join(head + [f"    return ({', '.join(fab)},)"])
        env = {"_cos": math.cos, "_sin": math.sin, "_atan2": math.atan2, "_hypot": math.hypot}
        fns = []
        for src in (src_ray, src_err, src_jac, src_fab):
            ns = dict(env)
            exec(compile(src, "<gimbal_jax.runtime.kinematics closed form>", "exec"), ns)
            fns.append(ns["_f"])
        self._ray_fn, self._err_fn, self._jac_fn, self._fab_fn = fns

    # ---- population (n, P), structure of arrays
    def _expand(self, chain) -> None:
        """Trigonometric-polynomial form of the chain (exact, no approximation).

        Rot(a, q) = P + cos q · Q + sin q · K with P = a aᵀ, Q = I − P, K = [a]×, so
        C(q) = o_1 + R_1 o_2 + … + R_1…R_n c and LOS(q) = R_1…R_n l are linear in the
        3ⁿ products φ_b(q) = Π_i β_{b_i}(q_i), β = (1, cos, sin): [C; LOS; up] = W φ(q).
        (then rewritten in product-to-sum form by :meth:`_to_trig`).
        """
        import itertools

        n = self.n
        G = _rotation_factors(chain["axes"])
        origins = np.asarray(chain["origins"], np.float64)
        cam, los, up = (np.asarray(v, np.float64) for v in (self.cam, self.los, self.up))
        W = np.zeros((9, 3 ** n))
        for col, b in enumerate(itertools.product(range(3), repeat=n)):
            M = np.eye(3)
            cam_col = np.zeros(3)
            for k in range(n):
                # term R_1…R_{k-1} o_k: constant in q_k…q_n, i.e. only where b_j = 0 (β=1)
                # for j ≥ k, with the identity (not P_j) as coefficient of joint j
                if all(bj == 0 for bj in b[k:]):
                    cam_col += M @ origins[k]
                M = M @ G[k][b[k]]
            W[0:3, col] = cam_col + M @ cam
            W[3:6, col] = M @ los
            W[6:9, col] = M @ up
        self._W = W
        self._W_ray = np.ascontiguousarray(W[:6])
        # rows for the pointing error in few NumPy calls: [l_yzx; l_zxy; l] and
        # [C_zxy; C_yzx; C] (cyclic permutations of x, y, z), so that with d = T − C
        # l × d = l_yzx·d_zxy − l_zxy·d_yzx and l·d are two products of (9, P) blocks
        yzx, zxy = [1, 2, 0], [2, 0, 1]
        C, L = W[0:3], W[3:6]
        self._W_err = np.ascontiguousarray(np.vstack([L[yzx], L[zxy], L, C[zxy], C[yzx], C]))
        self._to_trig(n)

    def _to_trig(self, n: int) -> None:
        """Rewrite W φ(q) as V τ(q), τ = [cos(k·q); sin(k·q); 1] over frequency vectors
        k ∈ {−1, 0, 1}ⁿ (one of each ±k pair): the product-to-sum identities, done by
        expanding β = 1, cos, sin into e^{±iq} (cos q = (e^{iq} + e^{−iq})/2, …).
        τ is one matmul and one ``cos`` away from x (sin u = cos(u − π/2)), so a
        population's FK costs four NumPy calls.  Exact up to round-off (~1e-16).
        """
        import itertools

        beta = ({0: 1.0 + 0j}, {1: 0.5 + 0j, -1: 0.5 + 0j}, {1: -0.5j, -1: 0.5j})
        half = [k for k in itertools.product((-1, 0, 1), repeat=n)
                if any(k) and next(v for v in k if v) > 0]      # first non-zero entry +1
        index = {k: j for j, k in enumerate(half)}
        m = len(half)
        C = np.zeros((2 * m + 1, 3 ** n))                      # φ = Cᵀ τ
        for col, b in enumerate(itertools.product(range(3), repeat=n)):
            terms = {(): 1.0 + 0j}
            for bi in b:
                terms = {kk + (ki,): c * ci for kk, c in terms.items()
                         for ki, ci in beta[bi].items()}
            for k, c in terms.items():
                if not any(k):
                    C[2 * m, col] += c.real
                elif k in index:     # c_k e^{ik·q} + conj: 2 Re c_k cos − 2 Im c_k sin
                    C[index[k], col] += 2.0 * c.real
                    C[m + index[k], col] -= 2.0 * c.imag
        K = np.array(half, dtype=np.float64).reshape(m, n)
        self._freq = np.ascontiguousarray(np.vstack([K, K, np.zeros((1, n))]))  # (2m+1, n)
        self._phase = np.concatenate([np.zeros(m), np.full(m, np.pi / 2), [0.0]]).reshape(-1, 1)
        self._V = self._W @ C.T
        self._V_ray = np.ascontiguousarray(self._V[:6])
        self._V_err = self._W_err @ C.T

    def trig(self, x: np.ndarray) -> np.ndarray:
        """τ(x), (2m+1, P): cos(k·x), sin(k·x) and a row of ones, for x (n, P) rad."""
        return np.cos(self._freq @ x - self._phase)

    def population_ray(self, x: np.ndarray, with_up: bool = False):
        """(camera (3, P) m, LOS (3, P)[, camera up (3, P)]) for x (n, P) rad."""
        out = (self._V if with_up else self._V_ray) @ self.trig(x)
        if with_up:
            return out[0:3], out[3:6], out[6:9]
        return out[0:3], out[3:6]

    def population_error(self, x: np.ndarray, target) -> np.ndarray:
        """Pointing error (P,) rad for x (n, P) and target (3,) m (atan2 form)."""
        t = np.asarray(target, np.float64)
        t9 = np.concatenate([t[[2, 0, 1]], t[[1, 2, 0]], t]).reshape(9, 1)
        return self.population_error9(x, t9)

    def population_error9(self, x: np.ndarray, t9: np.ndarray) -> np.ndarray:
        """:meth:`population_error` with the target given as t9 = [T_zxy; T_yzx; T] (9, 1)."""
        return self.population_error_w(x, self.error_matrix(t9))

    # products φ(x) of (1, cos x_i, sin x_i) and the error for a fixed target in few
    # NumPy calls (the DE objective: one call per generation)
    def error_matrix(self, t9: np.ndarray) -> np.ndarray:
        """(18, 3ⁿ) matrix M with M φ(q) = [l_yzx; −l_zxy; l; d_zxy; d_yzx; d], d = T − C,
        for the target t9 = [T_zxy; T_yzx; T] (9, 1) (the constant φ_0 = 1 carries T)."""
        M = np.empty((18, self._W_err.shape[1]))
        M[0:9] = self._W_err[0:9]
        M[3:6] *= -1.0
        M[9:18] = -self._W_err[9:18]
        M[9:18, 0] += np.asarray(t9, np.float64).reshape(9)
        return M

    def phi(self, x: np.ndarray) -> np.ndarray:
        """φ(x) (3ⁿ, P): Π_i β_{b_i}(x_i), β = (1, cos, sin), b in ``itertools.product``
        order (first joint major), for x (n, P) rad.  For n = 2 the result is this
        chain's scratch buffer, overwritten by the next call (not thread-safe)."""
        n, pop = x.shape
        views = self._beta_buf.get(pop)
        if views is None:
            buf = np.ones((3, n, pop))
            out = np.empty((9, pop)) if n == 2 else None
            views = self._beta_buf[pop] = (buf, buf[1:], buf[:, 0, None, :],
                                           buf[None, :, 1, :] if n == 2 else None, out,
                                           None if out is None else out.reshape(3, 3, pop))
        buf, trig, b0, b1, out, out33 = views
        np.cos(x - _HALF_PI2, out=trig)                     # cos x, sin x = cos(x − π/2)
        if n == 2:
            np.multiply(b0, b1, out=out33)                  # φ[b0, b1] = β0[b0] β1[b1]
            return out
        out = buf[:, 0]
        for i in range(1, n):
            out = (out[:, None, :] * buf[None, :, i]).reshape(-1, pop)
        return out

    def population_error_w(self, x: np.ndarray, M: np.ndarray) -> np.ndarray:
        """Pointing error (P,) rad for x (n, P), M from :meth:`error_matrix`."""
        out = M @ self.phi(x)                               # (18, P)
        c = _CROSS_DOT @ (out[0:9] * out[9:18])             # [l × d; l · d] (4, P)
        return np.arctan2(np.hypot(np.hypot(c[0], c[1]), c[2]), c[3])


_HALF_PI2 = np.array([0.0, np.pi / 2]).reshape(2, 1, 1)
# rows of [l_yzx d_zxy; −l_zxy d_yzx; l d] summed into l × d (3 rows) and l · d (1 row)
_CROSS_DOT = np.array([[1, 0, 0, 1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 1, 0, 0, 0, 0],
                       [0, 0, 1, 0, 0, 1, 0, 0, 0], [0, 0, 0, 0, 0, 0, 1, 1, 1]], np.float64)


def population_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """atan2(|a×b|, a·b) column by column for a, b (3, P)."""
    cx = a[1] * b[2] - a[2] * b[1]
    cy = a[2] * b[0] - a[0] * b[2]
    cz = a[0] * b[1] - a[1] * b[0]
    return np.arctan2(np.sqrt(cx * cx + cy * cy + cz * cz), (a * b).sum(axis=0))
