"""Levenberg–Marquardt on the LOS residual (for ``dls`` and the hybrid's polish).

Residual r(q) = LOS(q) − (T − C(q)) / |T − C(q)|, (3,); |r| ≈ pointing error.
Step: (JᵀJ + λ (diag(JᵀJ) + εI)) δ = −Jᵀr (Marquardt 1963); λ shrinks ×0.3 on
an accepted step and grows ×10 on a rejected one (adaptive damping).  Steps
that would leave the joint limits are projected back (clamped).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from ..model.chain import Chain
from ..model.geometry import clamp_to_limits, forward, pointing_error


def los_residual(chain: Chain, q: jnp.ndarray, target: jnp.ndarray) -> jnp.ndarray:
    pose = forward(chain, q)
    d = target - pose.camera
    return pose.los - d / jnp.maximum(jnp.linalg.norm(d), 1e-30)


def lm_step(chain: Chain, target: jnp.ndarray, q: jnp.ndarray, err: jnp.ndarray,
            lam: jnp.ndarray):
    """One damped Gauss–Newton step; returns (q, err, lam, accepted)."""
    r = los_residual(chain, q, target)
    J = jax.jacfwd(lambda qq: los_residual(chain, qq, target))(q)  # (3, n)
    JtJ = J.T @ J
    n = q.shape[0]
    A = JtJ + lam * (jnp.diag(jnp.diag(JtJ)) + 1e-9 * jnp.eye(n, dtype=q.dtype))
    delta = -jnp.linalg.solve(A, J.T @ r)
    q_new = clamp_to_limits(chain, q + delta)
    err_new = pointing_error(chain, q_new, target)
    ok = jnp.isfinite(err_new) & (err_new < err)
    q = jnp.where(ok, q_new, q)
    err = jnp.where(ok, err_new, err)
    lam = jnp.where(ok, lam * 0.3, lam * 10.0)
    lam = jnp.clip(lam, 1e-12, 1e8)
    return q, err, lam, ok


def lm_polish(chain: Chain, target: jnp.ndarray, q: jnp.ndarray, steps: int,
              lam0: float = 1e-3):
    """``steps`` LM iterations from q; returns (q, err, history (steps,))."""
    err0 = pointing_error(chain, q, target)

    def body(carry, _):
        q, err, lam = carry
        q, err, lam, _ = lm_step(chain, target, q, err, lam)
        return (q, err, lam), err

    (q, err, _), hist = jax.lax.scan(body, (q, err0, jnp.asarray(lam0, q.dtype)),
                                     None, length=steps)
    return q, err, hist
