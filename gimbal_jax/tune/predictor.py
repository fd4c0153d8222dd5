"""Tuning the setpoint predictor's parameters by gradients (``gimbal-jax tune``).

The predictor (components/predictor.py) sits outside the feedback loop: what it
costs is the reference error q_r(t) − q*(t) between 50 Hz IK updates, q* the
exact joint angles of the target at every control period (the analytic IK of the
trajectory).  Its parameters are tuned on the validation trajectories by Adam on
the mean squared reference error, through a ``lax.scan`` of the predictor itself:

    alpha_beta   α = σ(θ₁),  β = (4 − 2α) σ(θ₂)   (inside the stable region)
    kalman       λ = exp(θ₁)

Kinds without parameters (hold, constant_velocity, constant_acceleration) are
left alone.  The result is one value per parameter for every joint (the config's
``controller.predictor_params`` are scalars).
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
import optax

from ..components import predictor as P

TUNED = {"alpha_beta": ("alpha", "beta"), "kalman": ("tracking_index",)}


def reference_angles(chain, trajectories, duration_s: float, dt: float, distance: float):
    """(n_traj, n_steps, n) exact joint angles of each trajectory's target (analytic IK)."""
    from ..components.trajectories import target_point, trajectory_index
    from ..solvers import get_solver
    from ..solvers.base import Problem
    solver = get_solver("analytic")
    params = solver.default_params()
    n = chain.axes.shape[0]
    t = jnp.arange(round(duration_s / dt)) * dt
    out = []
    for name in trajectories:
        k = trajectory_index(name)
        pts = jax.vmap(lambda tt: target_point(k, tt, distance, jnp))(t)
        q = jax.vmap(lambda p: solver.solve(Problem(chain, p, jnp.zeros(n)),
                                            jax.random.key(0), params).q)(pts)
        out.append(jnp.unwrap(q, axis=0))
    return jnp.stack(out)


def _params(kind: str, theta, n):
    base = P.PredictorParams(alpha=jnp.full(n, 0.5), beta=jnp.full(n, 0.2),
                             tracking_index=jnp.full(n, 1.0))
    if kind == "alpha_beta":
        a = jax.nn.sigmoid(theta[0])
        return base._replace(alpha=jnp.full(n, a),
                             beta=jnp.full(n, (4.0 - 2.0 * a) * jax.nn.sigmoid(theta[1])))
    return base._replace(tracking_index=jnp.full(n, jnp.exp(theta[0])))


def reference_error(kind: str, theta, q_star, ik_every: int, dt: float):
    """Mean squared reference error (rad²) of the predictor on q_star (n_traj, steps, n)."""
    kidx = P.predictor_index(kind)
    T = ik_every * dt
    n = q_star.shape[-1]
    pp = _params(kind, theta, n)

    def one(q):
        periods = q.reshape(-1, ik_every, n)
        s0 = P.PredictorState(x=periods[0, 0], v=(periods[1, 0] - periods[0, 0]) / T,
                              a=jnp.zeros(n), z1=periods[0, 0], z2=periods[0, 0])

        def period(s, qs):
            s = P.predictor_update(kidx, pp, s, qs[0], T, jnp)
            tau = jnp.arange(ik_every) * dt
            qr = s.x[None] + s.v[None] * tau[:, None] + 0.5 * s.a[None] * tau[:, None] ** 2
            return s, jnp.mean((qr - qs) ** 2)

        _, errs = jax.lax.scan(period, s0, periods[2:])
        return jnp.mean(errs)

    return jnp.mean(jax.vmap(one)(q_star))


def initial_theta(kind: str, pp) -> np.ndarray:
    if kind == "alpha_beta":
        a = float(pp.alpha)
        return np.array([math.log(a / (1 - a)) if a < 1 else 6.0,
                         math.log(pp.beta / (4 - 2 * a - pp.beta))])
    return np.array([math.log(pp.tracking_index)])


def theta_to_config(kind: str, theta) -> dict:
    p = _params(kind, jnp.asarray(theta), 1)
    return {k: float(np.asarray(getattr(p, k))[0]) for k in TUNED[kind]}


def tune_predictor(kind: str, pp, q_star, ik_every: int, dt: float, steps: int = 100,
                   learning_rate: float = 0.1):
    """(initial config values, tuned config values, (first, last) RMS error rad)."""
    theta = jnp.asarray(initial_theta(kind, pp), jnp.float32)
    f = jax.jit(jax.value_and_grad(lambda th: reference_error(kind, th, q_star, ik_every, dt)))
    tx = optax.chain(optax.clip_by_global_norm(1.0), optax.adam(learning_rate))
    state = tx.init(theta)
    first = None
    for _ in range(steps):
        loss, g = f(theta)
        if not np.isfinite(float(loss)) or not np.all(np.isfinite(np.asarray(g))):
            from .optimise import TuneError
            raise TuneError(f"predictor {kind}: the reference error or its gradient is not "
                            f"finite at {theta_to_config(kind, theta)}")
        first = float(loss) if first is None else first
        upd, state = tx.update(g, state, theta)
        theta = optax.apply_updates(theta, upd)
    last = float(f(theta)[0])
    return (theta_to_config(kind, initial_theta(kind, pp)), theta_to_config(kind, theta),
            (math.sqrt(first), math.sqrt(last)))
