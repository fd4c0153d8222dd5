"""Rigid-body dynamics of the joint chain, from its Lagrangian by autodiff.

The links' frames come from the one forward kinematics (:func:`geometry.forward`);
nothing here repeats it.  Link i is a rigid body attached to the frame of joint
i (after the joint rotation): mass m_i, centre of mass c_i and inertia tensor
I_i about the COM, both in that frame.  The equations of motion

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
NumPy twin (``gimbal_jax.runtime.plant``) derives the same terms independently
(Jacobian form of M, recursive Newton–Euler for h); the tests compare them.

All functions act on one configuration (vmap them for batches).
"""
from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .chain import Chain
from .geometry import _forward_components, _mv, forward


class Bodies(NamedTuple):
    """Rigid bodies of the links, one per joint, outermost first.

    mass:    (n,) kg
    com:     (n, 3) m, centre of mass in the joint's frame
    inertia: (n, 3, 3) kg m^2, about the COM, joint frame
    """

    mass: jnp.ndarray
    com: jnp.ndarray
    inertia: jnp.ndarray


def _vee(w: jnp.ndarray) -> jnp.ndarray:
    """(…, 3) axial vector of the skew part of (…, 3, 3) matrices."""
    s = 0.5 * (w - jnp.swapaxes(w, -1, -2))
    return jnp.stack([s[..., 2, 1], s[..., 0, 2], s[..., 1, 0]], axis=-1)


def link_frames(chain: Chain, bodies: Bodies, q: jnp.ndarray) -> tuple[jnp.ndarray, jnp.ndarray]:
    """COM positions (n, 3) m and link rotations (n, 3, 3), base frame."""
    pose = forward(chain, q)
    rot = pose.joint_rotations
    com = pose.joint_positions + jnp.einsum("nij,nj->ni", rot, bodies.com)
    return com, rot


def _link_components(chain: Chain, bodies: Bodies, q: jnp.ndarray):
    """Per link k: joint origin p_k, rotation R_k, world axis z_k and COM c_k, as
    component lists (elementwise, so autodiff through them stays fused)."""
    n = chain.n_joints
    positions, rotations, _, _, _ = _forward_components(chain, [q[i] for i in range(n)])
    axes = [_mv(rotations[k], [chain.axes[k, a] for a in range(3)]) for k in range(n)]
    coms = [[positions[k][a] + v for a, v in enumerate(
        _mv(rotations[k], [bodies.com[k, b] for b in range(3)]))] for k in range(n)]
    return positions, rotations, axes, coms


def _cross3(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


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
            arm = [c[k][a] - p[j][a] for a in range(3)]
            zxr = _cross3(z[j], arm)
            w = [w[a] + z[j][a] * qd[j] for a in range(3)]
            v = [v[a] + zxr[a] * qd[j] for a in range(3)]
        wbody = [R[k][0][a] * w[0] + R[k][1][a] * w[1] + R[k][2][a] * w[2] for a in range(3)]
        t_rot = sum(wbody[a] * bodies.inertia[k, a, b] * wbody[b]
                    for a in range(3) for b in range(3))
        T = T + 0.5 * bodies.mass[k] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]) + 0.5 * t_rot
    return T


def potential_energy(chain: Chain, bodies: Bodies, q: jnp.ndarray,
                     gravity_base: jnp.ndarray) -> jnp.ndarray:
    """V (J) of the links in gravity ``gravity_base`` (3,) m/s^2, base axes: −Σ m gᵀp_c."""
    return _potential(chain, bodies, _link_components(chain, bodies, q), gravity_base)


def _potential(chain, bodies, links, gravity_base):
    c = links[3]
    return -sum(bodies.mass[k] * sum(c[k][a] * gravity_base[a] for a in range(3))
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
