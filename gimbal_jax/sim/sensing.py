"""Sensors of the closed loop besides the motor encoder the controller reads.

:class:`AuxSensors` runs what ``PlantModel.sensors`` declares present — the
load-side absolute encoder and the payload rate gyro (components/sensors.py),
each through its delay line — and accumulates what they see: the LOS error the
load encoder would show, and the gyro's RMS error against the payload's true
inertial rate.  Absent sensors cost nothing (decided at trace time) and report NaN.
Their randomness comes from their own hash streams of the case's key.

The gyro's delayed reading is also what the stabilised controller reads
(:meth:`AuxSensors.joint_rate`): the sample taken at the end of step s is the
controller's input at step s + 1, as for the encoders.
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp

from ..components import sensors as sens
from ..model.geometry import angle_between, camera_ray, forward
from ..model.plant import base_rate
from ..model.smallmat import inv_components
from ..solvers.rng import lane_seed, normal


class AuxState(NamedTuple):
    """What the auxiliary sensors carry from step to step (None: the sensor is absent)."""

    le_delay: Any    # (d_le, n) rad: the load encoder's delay line, oldest first (D1)
    gyro: Any        # GyroState: the bias random walk (G1) and low-pass state (G3), (n,) rad/s
    gyro_delay: Any  # (d_gy, n) rad/s: the gyro's delay line of readings, oldest first (D1)
    gyro_read: Any   # (n,) rad/s: the delayed reading the controller reads at the next step


class AuxSums(NamedTuple):
    """The auxiliary sensors' running sums over the control steps (zero when absent)."""

    le_err: Any      # () rad: Σ LOS error the load encoder would show
    gyro_err_sq: Any  # () (rad/s)²: Σ mean over axes of (gyro reading − true inertial rate)²


class AuxSensors:
    """model: PlantModel; root: the case's JAX key; dt (s, float): control period;
    dtype: the loop's float dtype."""

    def __init__(self, model, root, dt: float, dtype):
        self.model, self.chain, self.n, self.dtype = model, model.chain, model.n_joints, dtype
        sn = self.sn = model.sensors
        rate = 1.0 / dt
        self.has_le, self.has_gyro = sn.load_encoder_bits > 0, len(sn.gyro) > 0
        self.d_le = sens.delay_samples(sn.load_encoder_delay_s, rate)
        self.d_gy = sens.delay_samples(sn.gyro_delay_s, rate)
        self.le_seed = lane_seed(jax.random.fold_in(root, 1 << 22))
        self.gy_seed = lane_seed(jax.random.fold_in(root, 1 << 23))
        if self.has_gyro:
            n = self.n
            # sensitive axes fixed in the payload: the joint axes of the zero pose
            rot0 = forward(self.chain, jnp.zeros(n, dtype)).joint_rotations
            self.g_axes = jnp.stack([rot0[-1].T @ (rot0[i] @ self.chain.axes[i])
                                     for i in range(n)])
            nd, bias_sd, rrw, bw, fs, lsb = sn.gyro
            p = sens.gyro_params(nd, bias_sd * normal(self.gy_seed, -1, (n,), dtype), rrw, bw,
                                 fs, lsb, n=n, xp=jnp)
            self.gyro_p = jax.tree.map(lambda x: jnp.asarray(x, dtype), p)

    def _load_encoder(self, ps, step):
        sn = self.sn
        noise = (normal(self.le_seed, step, (self.n,), self.dtype)
                 if sn.load_encoder_noise_counts else None)
        return sens.absolute_encoder(ps.q, sn.load_encoder_bits, sn.load_encoder_noise_counts,
                                     noise, jnp).angle

    def _gyro_truth(self, ps):
        """Payload inertial rate about each gyro axis: ω_b + Σ z_k q̇_k (base axes)."""
        rot = forward(self.chain, ps.q).joint_rotations
        z = [rot[k] @ self.chain.axes[k] for k in range(self.n)]
        w = base_rate(self.model, ps.t + ps.t_lo)[0] + sum(z[k] * ps.qd[k]
                                                           for k in range(self.n))
        return jnp.stack([(rot[-1] @ self.g_axes[i]) @ w for i in range(self.n)])

    def init(self, st0) -> tuple[AuxState, AuxSums]:
        """The sensors' state and sums at t = 0 (plant state ``st0``)."""
        zero = jnp.zeros((), self.dtype)
        le_delay = gyro = gyro_delay = gyro_read = None
        if self.has_le:
            le_delay = sens.delay_init(self.d_le, self._load_encoder(st0, 0), jnp)
        if self.has_gyro:
            w0 = self._gyro_truth(st0)
            gyro = sens.gyro_init(w0, jnp)._replace(walk=jnp.zeros(self.n, self.dtype))
            gyro_delay = sens.delay_init(self.d_gy, w0, jnp)
            gyro_read = w0 + self.gyro_p.bias   # the reading before the first sample
        return AuxState(le_delay, gyro, gyro_delay, gyro_read), AuxSums(zero, zero)

    def step(self, st: AuxState, sums: AuxSums, ps, s, target, dt
             ) -> tuple[AuxState, AuxSums]:
        """After control step s: ps the plant state at its end, target (3,) m base frame."""
        if self.has_le:  # load-side absolute encoder: what it would show of the pointing
            buf, q_le = sens.delay_step(st.le_delay, self._load_encoder(ps, s + 1), jnp)
            cam, los = camera_ray(self.chain, q_le)
            st = st._replace(le_delay=buf)
            sums = sums._replace(le_err=sums.le_err + angle_between(los, target - cam))
        if self.has_gyro:  # payload rate gyro against the true inertial rate
            truth = self._gyro_truth(ps)
            gz = normal(self.gy_seed, s, (2, self.n), self.dtype)
            gy, reading = sens.gyro_step(self.gyro_p, st.gyro, truth, gz, dt, jnp)
            buf, reading = sens.delay_step(st.gyro_delay, reading, jnp)
            st = st._replace(gyro=gy, gyro_delay=buf, gyro_read=reading)
            sums = sums._replace(
                gyro_err_sq=sums.gyro_err_sq + jnp.mean(jnp.square(reading - truth)))
        return st, sums

    def joint_rate(self, st: AuxState, ps, q_hat):
        """The joint rates (n,) rad/s the gyro reading gives at the measured angles q̂:
        ω_g = G(q̂) q̇ + P(q̂) ω_b  with  G_ij = a_i·z_j,  P_i = a_i·ω_b  (a_i the sensitive
        axis i and z_j the joint axes in base axes at q̂), solved for q̇.  The base
        rate ω_b comes from the platform's attitude reference (the same ideal
        source that gives the IK its base attitude)."""
        rot = forward(self.chain, q_hat).joint_rotations
        z = [rot[k] @ self.chain.axes[k] for k in range(self.n)]
        a = [rot[-1] @ self.g_axes[i] for i in range(self.n)]
        w_b = base_rate(self.model, ps.t + ps.t_lo)[0]
        rhs = [st.gyro_read[i] - jnp.dot(a[i], w_b) for i in range(self.n)]
        G_inv = inv_components([[jnp.dot(a[i], z[j]) for j in range(self.n)]
                                for i in range(self.n)])
        return jnp.stack([sum(G_inv[i][j] * rhs[j] for j in range(self.n))
                          for i in range(self.n)])

    def metrics(self, sums: AuxSums, n_steps: int):
        """(load-encoder LOS error deg, gyro RMS error deg/s), NaN where absent."""
        nan = jnp.asarray(jnp.nan, self.dtype)
        le = jnp.rad2deg(sums.le_err / n_steps) if self.has_le else nan
        gy = jnp.rad2deg(jnp.sqrt(sums.gyro_err_sq / n_steps)) if self.has_gyro else nan
        return le, gy
