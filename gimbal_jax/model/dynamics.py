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
from .geometry import forward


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


def kinetic_energy(chain: Chain, bodies: Bodies, q: jnp.ndarray, qd: jnp.ndarray,
                   omega_base: jnp.ndarray) -> jnp.ndarray:
    """T (J) of the links; q, qd (n,) rad, rad/s; omega_base (3,) rad/s, base axes."""
    (com, rot), (com_dot, rot_dot) = jax.jvp(
        lambda qq: link_frames(chain, bodies, qq), (q,), (qd,))
    # Angular velocity relative to the base: ω̂ = Ṙ Rᵀ; then add the base rate.
    omega = _vee(rot_dot @ jnp.swapaxes(rot, -1, -2)) + omega_base
    vel = com_dot + jnp.cross(omega_base, com)
    inertia_base = rot @ bodies.inertia @ jnp.swapaxes(rot, -1, -2)  # R I Rᵀ
    t_lin = 0.5 * jnp.sum(bodies.mass * jnp.sum(vel * vel, axis=-1))
    t_rot = 0.5 * jnp.sum(jnp.einsum("ni,nij,nj->n", omega, inertia_base, omega))
    return t_lin + t_rot


def potential_energy(chain: Chain, bodies: Bodies, q: jnp.ndarray,
                     gravity_base: jnp.ndarray) -> jnp.ndarray:
    """V (J) of the links in gravity ``gravity_base`` (3,) m/s^2, base axes: −Σ m gᵀp_c."""
    com, _ = link_frames(chain, bodies, q)
    return -jnp.sum(bodies.mass * (com @ gravity_base))


def lagrangian(chain: Chain, bodies: Bodies, q, qd, omega_base, gravity_base) -> jnp.ndarray:
    """L = T − V (J)."""
    return (kinetic_energy(chain, bodies, q, qd, omega_base)
            - potential_energy(chain, bodies, q, gravity_base))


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
    """
    def momentum(qq, wb):
        return jax.grad(lagrangian, argnums=3)(chain, bodies, qq, qd, wb, gravity_base)

    _, dp = jax.jvp(momentum, (q, omega_base), (qd, omega_base_dot))
    dl_dq = jax.grad(lagrangian, argnums=2)(chain, bodies, q, qd, omega_base, gravity_base)
    return dp - dl_dq


def rigid_body_terms(chain: Chain, bodies: Bodies, q, qd, omega_base, omega_base_dot,
                     gravity_base) -> tuple[jnp.ndarray, jnp.ndarray]:
    """(M (n, n), h (n,)) so that M q̈ + h = τ."""
    return (mass_matrix(chain, bodies, q),
            bias_torque(chain, bodies, q, qd, omega_base, omega_base_dot, gravity_base))
