"""Rigid-body dynamics of the joint chain, from its Lagrangian by autodiff.

The links' frames come from the one forward kinematics (in its component form,
``geometry._forward_components``); nothing here repeats it.  Link i is a rigid
body attached to the frame of joint i (after the joint rotation): mass m_i,
centre of mass c_i and inertia tensor I_i about the COM, both in that frame.  The equations of motion

    M(q) q̈ + h(q, q̇, t) = τ                                   (Lagrange)
    h = (∂p/∂q) q̇ + (∂p/∂ω_b) ω̇_b − ∂L/∂q,   p = ∂L/∂q̇,   M = ∂²L/∂q̇²

follow from L = T − V with, for every link (all vectors in base coordinates)

    T = Σ_i ½ m_i |v_i|² + ½ ω_iᵀ (R_i I_i R_iᵀ) ω_i
    v_i = ṗ_ci + ω_b × p_ci,      ω_i = vee(Ṙ_i R_iᵀ) + ω_b
    V = −Σ_i m_i g_bᵀ p_ci,       p_ci = P_i + R_i c_i

where ω_b(t) is the angular rate of the base (the platform carrying the
gimbal, expressed in base axes) and g_b the gravity vector in base axes.  So
the elevation-dependent azimuth inertia, Coriolis/centrifugal coupling, mass
imbalance and base-motion coupling appear without being written by hand.  The
NumPy twin (``gimbal_jax.twin.plant``) derives the same terms independently
(Jacobian form of M, recursive Newton–Euler for h); the tests compare them.

All functions act on one configuration (vmap them for batches).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .chain import Chain
from .geometry import _cross3, _dot, _forward_components, _mv
from .static import barrier_traced, diff, is_zero, mul, total


class Bodies(NamedTuple):
    """Rigid bodies of the links, one per joint, outermost first.

    mass:    (n,) kg
    com:     (n, 3) m, centre of mass in the joint's frame
    inertia: (n, 3, 3) kg m^2, about the COM, joint frame
    """

    mass: jnp.ndarray
    com: jnp.ndarray
    inertia: jnp.ndarray


def _link_components(chain: Chain, bodies: Bodies, q: jnp.ndarray):
    """Per link k: joint origin p_k, rotation R_k, world axis z_k and COM c_k, as
    component lists (elementwise, so autodiff through them stays fused)."""
    n = chain.n_joints
    positions, rotations, _, _, _ = _forward_components(chain, [q[i] for i in range(n)])
    axes = [_mv(rotations[k], [chain.axes[k, a] for a in range(3)]) for k in range(n)]
    coms = [[total([positions[k][a], v]) for a, v in enumerate(
        _mv(rotations[k], [bodies.com[k, b] for b in range(3)]))] for k in range(n)]
    return positions, rotations, axes, coms


def kinetic_energy(chain: Chain, bodies: Bodies, q: jnp.ndarray, qd: jnp.ndarray,
                   omega_base: jnp.ndarray) -> jnp.ndarray:
    """T (J) of the links; q, qd (n,) rad, rad/s; omega_base (3,) rad/s, base axes.

    Link k: ω_k = ω_b + Σ_{j≤k} z_j q̇_j, v_k = ω_b × c_k + Σ_{j≤k} z_j × (c_k − p_j) q̇_j
    (the Jacobian form of ṗ_c and Ṙ Rᵀ in a base rotating at ω_b);
    T = Σ_k ½ m_k |v_k|² + ½ (R_kᵀ ω_k)ᵀ I_k (R_kᵀ ω_k).  Written component by
    component: the Lagrangian's autodiff derivatives then stay elementwise.
    """
    return _kinetic(chain, bodies, _link_components(chain, bodies, q), qd, omega_base)


def _kinetic(chain, bodies, links, qd, omega_base):
    n = chain.n_joints
    p, R, z, c = links
    wb = [omega_base[a] for a in range(3)]
    T = 0.0
    for k in range(n):
        w = list(wb)
        v = _cross3(wb, c[k])
        for j in range(k + 1):
            arm = [diff(c[k][a], p[j][a]) for a in range(3)]
            zxr = _cross3(z[j], arm)
            w = [total([w[a], mul(z[j][a], qd[j])]) for a in range(3)]
            v = [total([v[a], mul(zxr[a], qd[j])]) for a in range(3)]
        wbody = [_dot([R[k][r][a] for r in range(3)], w) for a in range(3)]
        t_rot = total(mul(mul(wbody[a], bodies.inertia[k, a, b]), wbody[b])
                      for a in range(3) for b in range(3))
        T = T + 0.5 * bodies.mass[k] * _dot(v, v) + 0.5 * t_rot
    return T


def potential_energy(chain: Chain, bodies: Bodies, q: jnp.ndarray,
                     gravity_base: jnp.ndarray) -> jnp.ndarray:
    """V (J) of the links in gravity ``gravity_base`` (3,) m/s^2, base axes: −Σ m gᵀp_c."""
    return _potential(chain, bodies, _link_components(chain, bodies, q), gravity_base)


def _potential(chain, bodies, links, gravity_base):
    c = links[3]
    return -total(mul(bodies.mass[k], _dot(c[k], [gravity_base[a] for a in range(3)]))
                  for k in range(chain.n_joints))


def lagrangian(chain: Chain, bodies: Bodies, q, qd, omega_base, gravity_base) -> jnp.ndarray:
    """L = T − V (J); the link geometry is computed once for both."""
    links = _link_components(chain, bodies, q)
    return (_kinetic(chain, bodies, links, qd, omega_base)
            - _potential(chain, bodies, links, gravity_base))


def mass_matrix(chain: Chain, bodies: Bodies, q: jnp.ndarray) -> jnp.ndarray:
    """M(q) = ∂²T/∂q̇² (n, n) kg m^2 (T is quadratic in q̇, so any q̇ will do)."""
    zeros = jnp.zeros_like(q)
    w0 = jnp.zeros(3, dtype=q.dtype)
    m = jax.hessian(kinetic_energy, argnums=3)(chain, bodies, q, zeros, w0)
    return 0.5 * (m + m.T)  # exact symmetry (autodiff round-off differs per entry)


def bias_torque(chain: Chain, bodies: Bodies, q, qd, omega_base, omega_base_dot,
                gravity_base) -> jnp.ndarray:
    """h(q, q̇, t) (n,) N m: Coriolis, centrifugal, gravity and base-motion terms.

    From d/dt ∂L/∂q̇ − ∂L/∂q = τ with p(q, q̇, ω_b) = ∂L/∂q̇:
    d/dt p = M q̈ + (∂p/∂q) q̇ + (∂p/∂ω_b) ω̇_b, hence h = that minus M q̈ minus ∂L/∂q.
    One reverse pass gives (∂L/∂q, ∂L/∂q̇); one forward pass over it (jvp along
    (q̇, ω̇_b)) gives ṗ — a single forward-over-reverse evaluation.
    """
    def grads(qq, wb):
        return jax.grad(lagrangian, argnums=(2, 3))(chain, bodies, qq, qd, wb, gravity_base)

    (dl_dq, _), (_, dp) = jax.jvp(grads, (q, omega_base), (qd, omega_base_dot))
    return dp - dl_dq


def rigid_body_terms(chain: Chain, bodies: Bodies, q, qd, omega_base, omega_base_dot,
                     gravity_base) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(M (n, n), h (n,)) so that M q̈ + h = τ."""
    return (mass_matrix(chain, bodies, q),
            bias_torque(chain, bodies, q, qd, omega_base, omega_base_dot, gravity_base))


# --------------------------------------------------------------------------- closed form

class RigidLinearisation(NamedTuple):
    """Rigid-body terms at (q0, q̇0) and their first-order change in q (for a group
    of plant sub-steps; see plant.py).  n joints:

    Each field is a nested list of per-component arrays (``lin.mass[i][j]``), not a
    stacked array: under vmap each entry stays one contiguous (batch,) array, which
    keeps the sub-step elementwise; :func:`linearisation_arrays` stacks them.

    q0, qd0: (n,) rad, rad/s, the linearisation point
    mass:    (n, n) M(q0), kg m^2
    dmass:   (n, n, n) ∂M_ij/∂q_k at q0 (index [i, j, k])
    bias:    (n,) h(q0, q̇0, t) N m (Coriolis, centrifugal, gravity, base motion)
    coriolis_coef: (n, n, n) E_ijk = ∂M_ij/∂q_k − ½ ∂M_jk/∂q_i, so the velocity-
             quadratic part of h is c_i(q̇) = Σ_jk E_ijk q̇_j q̇_k (Christoffel form)
    stiffness: (n, n) ∂G/∂q at q0, G = ∂V/∂q the gravity torque
    gyroscopic: (n, n) ∂h/∂q̇ of the terms bilinear in q̇ and the base rate ω_b
    """

    q0: jnp.ndarray
    qd0: jnp.ndarray
    mass: jnp.ndarray
    dmass: jnp.ndarray
    bias: jnp.ndarray
    coriolis_coef: jnp.ndarray
    stiffness: jnp.ndarray
    gyroscopic: jnp.ndarray


def _mass_gravity_components(chain: Chain, bodies: Bodies, q, gravity_base,
                             base_columns: bool = True):
    """(M_ext as a nested (n+3)×(n+3) list, G as an n list) in closed form; without
    ``base_columns`` only the joint block M (n×n) of it.

    M_ext is the inertia of T in ξ = (q̇, ω_b): T = ½ ξᵀ M_ext ξ, with link k's
    COM velocity columns z_j × (c_k − p_j) (j ≤ k) and e_a × c_k (base rate a),
    and angular-velocity columns z_j and e_a; M_ext = Σ_k m_k J_vᵀ J_v +
    (R_kᵀ J_ω)ᵀ I_k (R_kᵀ J_ω) (the Jacobian form of ``_kinetic``).  G_j =
    ∂V/∂q_j = −Σ_k m_k g_bᵀ (z_j × (c_k − p_j)).  Component lists throughout:
    under vmap every entry is one contiguous (batch,) array, so forward-mode
    derivatives through it stay elementwise (no tiny-axis reductions).
    """
    n = chain.n_joints
    # Barrier: the link geometry is computed once and stored, not re-fused (and
    # recomputed) into each of the many entries below — XLA on CPU otherwise
    # duplicates it into every consumer (measured several times slower).
    p, R, z, c = barrier_traced(_link_components(chain, bodies, q))
    g = [gravity_base[a] for a in range(3)]
    e = [[1.0 if a == b else 0.0 for a in range(3)] for b in range(3)]
    size = n + 3 if base_columns else n
    M = [[0.0] * size for _ in range(size)]
    G = [0.0] * n
    for k in range(n):
        v_cols, w_cols = {}, {}
        for j in range(k + 1):
            v_cols[j] = _cross3(z[j], [diff(c[k][a], p[j][a]) for a in range(3)])
            w_cols[j] = z[j]
            G[j] = diff(G[j], mul(bodies.mass[k], _dot(g, v_cols[j])))
        for b in range(3 if base_columns else 0):
            v_cols[n + b] = _cross3(e[b], c[k])
            w_cols[n + b] = e[b]
        # angular columns in body axes: R_kᵀ w, then I_k (R_kᵀ w)
        wb = {col: [_dot([R[k][a][r] for a in range(3)], w) for r in range(3)]
              for col, w in w_cols.items()}
        Iw = {col: [_dot([bodies.inertia[k, r, s] for s in range(3)], w) for r in range(3)]
              for col, w in wb.items()}
        cols = sorted(v_cols)
        for ia, a_ in enumerate(cols):
            for b_ in cols[ia:]:
                term = total([mul(bodies.mass[k], _dot(v_cols[a_], v_cols[b_])),
                              _dot(wb[a_], Iw[b_])])
                M[a_][b_] = total([M[a_][b_], term])
    for a_ in range(size):
        for b_ in range(a_):
            M[a_][b_] = M[b_][a_]
    return M, G


def _full(x, like):
    return jnp.broadcast_to(jnp.asarray(x, like.dtype), like.shape[:-1])


def rigid_linearisation(chain: Chain, bodies: Bodies, q, qd, omega_base, omega_base_dot,
                        gravity_base) -> RigidLinearisation:
    """Exact M, h at (q, q̇) and the derivatives a group of sub-steps needs.

    From L = ½ ξᵀ M_ext(q) ξ − V(q), ξ = (q̇, ω_b):
      h_i = Σ_b M_ext[i, n+b] ω̇_b,b + Σ_k q̇_k (∂M_ext[i, :]/∂q_k) ξ
            − ½ ξᵀ (∂M_ext/∂q_i) ξ + G_i,
    the same equations as :func:`bias_torque` (tests compare them to round-off);
    one forward-mode pass per joint (unit tangent) over the closed form gives ∂/∂q.
    All sums are unrolled over the components (n ≤ 3).
    """
    n = chain.n_joints
    # a base known at trace time to be still (ω_b = ω̇_b = 0: the shared leaves of a
    # fixed-base batch, model/static.py): every term of the base-rate columns of M_ext
    # is a product with an exact zero, so only the joint block is formed — the same
    # values with a fifth of the entries to differentiate (n = 2: 3 of 15)
    still = is_zero(omega_base) and is_zero(omega_base_dot)
    size = n if still else n + 3
    dtype = jnp.result_type(q.dtype, chain.origins.dtype)

    def f(qq):
        M, G = _mass_gravity_components(chain, bodies, qq, gravity_base,
                                        base_columns=not still)
        return [[_full(x, qq) for x in row] for row in M], [_full(x, qq) for x in G]

    eye = jnp.eye(n, dtype=q.dtype)
    jv = jax.lax.optimization_barrier([jax.jvp(f, (q,), (eye[k],)) for k in range(n)])
    Mx, G = jv[0][0]
    dMx = [[[jv[k][1][0][a][b] for k in range(n)] for b in range(size)] for a in range(size)]
    dG = [[jv[k][1][1][i] for k in range(n)] for i in range(n)]
    v = [qd[j] for j in range(n)]
    xi = v if still else v + [omega_base[b] for b in range(3)]
    bias = []
    for i in range(n):
        ddt = sum(v[k] * sum(dMx[i][b][k] * xi[b] for b in range(size)) for k in range(n))
        quad = sum(xi[a] * sum(dMx[a][b][i] * xi[b] for b in range(size)) for a in range(size))
        if still:
            bias.append(ddt - 0.5 * quad + G[i])
        else:
            base = sum(Mx[i][n + b] * omega_base_dot[b] for b in range(3))
            bias.append(base + ddt - 0.5 * quad + G[i])
    # E_ijk = ∂M_ij/∂q_k − ½ ∂M_jk/∂q_i (Christoffel form of the velocity terms)
    E = [[[dMx[i][j][k] - 0.5 * dMx[j][k][i] for k in range(n)] for j in range(n)]
         for i in range(n)]
    # q̇–ω_b cross terms: B_ik = Σ_b (∂M_{i,b}/∂q_k − ∂M_{k,b}/∂q_i) ω_b
    if still:
        gyro = [[0.0] * n for _ in range(n)]
    else:
        wbk = [sum(dMx[i][n + b][k] * xi[n + b] for b in range(3)) for i in range(n)
               for k in range(n)]
        gyro = [[wbk[i * n + k] - wbk[k * n + i] for k in range(n)] for i in range(n)]
    cast = lambda x: _full(x, q).astype(dtype)
    tree = lambda x: jax.tree.map(cast, x)
    return RigidLinearisation(q0=tree([q[k] for k in range(n)]), qd0=tree(v),
                              mass=tree([row[:n] for row in Mx[:n]]),
                              dmass=tree([[row[:n] for row in dMx[i][:n]] for i in range(n)]),
                              bias=tree(bias), coriolis_coef=tree(E), stiffness=tree(dG),
                              gyroscopic=tree(gyro))


def _coriolis(E, v):
    n = len(v)
    return [sum(E[i][j][k] * v[j] * v[k] for j in range(n) for k in range(n)) for i in range(n)]


def linearised_components(lin: RigidLinearisation, q: list, qd: list):
    """(M, h) at (q, q̇) to first order in Δ = q − q0 about ``lin``, as component
    lists (M[i][j], h[i]; q, qd lists of per-joint arrays):

    M ≈ M0 + Σ_k ∂M/∂q_k Δ_k,
    h ≈ h0 + c(q̇) − c(q̇0) + B (q̇ − q̇0) + (∂G/∂q) Δ,  B the gyroscopic matrix,
    c_i(v) = Σ_jk E_ijk v_j v_k.

    This is exactly the dynamics of the Lagrangian ½ q̇ᵀ M_lin(q) q̇ − V_lin(q)
    (M_lin linear in q, V_lin quadratic), whose Christoffel symbols are constant
    — so a symplectic step over the group stays energy-consistent; the base
    rate is frozen at the group's midpoint value.
    """
    n = len(q)
    d = [q[k] - lin.q0[k] for k in range(n)]
    dv = [qd[k] - lin.qd0[k] for k in range(n)]
    c1, c0 = _coriolis(lin.coriolis_coef, qd), _coriolis(lin.coriolis_coef, lin.qd0)
    M = [[lin.mass[i][j] + sum(lin.dmass[i][j][k] * d[k] for k in range(n)) for j in range(n)]
         for i in range(n)]
    h = [lin.bias[i] + (c1[i] - c0[i])
         + sum(lin.gyroscopic[i][k] * dv[k] + lin.stiffness[i][k] * d[k] for k in range(n))
         for i in range(n)]
    return M, h


def linearised_terms(lin: RigidLinearisation, q, qd) -> tuple[jnp.ndarray, jnp.ndarray]:
    """:func:`linearised_components` for q, qd (n,) arrays: (M (n, n), h (n,))."""
    n = q.shape[-1]
    M, h = linearised_components(lin, [q[k] for k in range(n)], [qd[k] for k in range(n)])
    return (jnp.stack([jnp.stack(row, axis=-1) for row in M], axis=-2),
            jnp.stack(h, axis=-1))


def linearisation_arrays(lin: RigidLinearisation) -> dict:
    """The fields of an unbatched ``lin`` (nested component lists) as arrays: q0, qd0,
    bias (n,); mass, stiffness, gyroscopic (n, n); dmass, coriolis_coef (n, n, n)."""
    return {name: jnp.asarray(val) for name, val in lin._asdict().items()}
