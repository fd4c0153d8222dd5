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
from ..model.plant import base_gravity, base_rate
from ..model.smallmat import inv_components
from ..solvers.rng import lane_seed, normal


class AuxState(NamedTuple):
    """What the auxiliary sensors carry from step to step (None: the sensor is absent)."""

    le_delay: Any    # (d_le, n) rad: the load encoder's delay line, oldest first (D1)
    gyro: Any        # GyroState: the bias random walk (G1) and low-pass state (G3), (n,) rad/s
    gyro_delay: Any  # (d_gy, n) rad/s: the gyro's delay line of readings, oldest first (D1)
    gyro_read: Any   # (n,) rad/s: the delayed reading the controller reads at the next step
    imu: Any = None        # GyroState of the base IMU's three rate axes (G1, G3), rad/s
    imu_delay: Any = None  # (d_imu, 3) rad/s: its delay line (D1)
    imu_read: Any = None   # (3,) rad/s: the delayed base-rate reading, base axes
    att_read: Any = None   # (3, 3): the INS's base attitude R̂_b at the last sample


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
        self.has_imu = len(sn.base_imu) > 0
        if self.has_imu:   # the base IMU: three rate axes and an attitude error (rad)
            self.imu_seed = lane_seed(jax.random.fold_in(root, 1 << 25))
            self.d_imu = sens.delay_samples(sn.base_imu_delay_s, rate)
            nd, bias_sd, rrw, bw, fs, lsb = sn.base_imu
            p = sens.gyro_params(nd, bias_sd * normal(self.imu_seed, -1, (3,), dtype), rrw, bw,
                                 fs, lsb, n=3, xp=jnp)
            self.imu_p = jax.tree.map(lambda x: jnp.asarray(x, dtype), p)
            self.att_err = sn.base_attitude_error * normal(self.imu_seed, -2, (3,), dtype)
        n = self.n
        # gyro sensitive axes fixed in the payload: the joint axes of the zero pose
        rot0 = forward(self.chain, jnp.zeros(n, dtype)).joint_rotations
        self.g_axes = jnp.stack([rot0[-1].T @ (rot0[i] @ self.chain.axes[i])
                                 for i in range(n)])
        mis, sf, kg = sn.gyro_errors
        self.gyro_errors = self.has_gyro and bool(mis or sf or kg)
        if self.gyro_errors:   # this seed's axis tilts and scale-factor errors
            from ..model.plant import so3_exp
            tilt = mis * normal(self.gy_seed, -3, (n, 3), dtype)
            self.sensed_axes = [so3_exp(tilt[i]) @ self.g_axes[i] for i in range(n)]
            self.scale_err = sf * normal(self.gy_seed, -4, (n,), dtype)
        if self.has_gyro:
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
        """(true, sensed) payload inertial rate (n,) rad/s about each gyro axis:
        ω = ω_b + Σ z_k q̇_k (base axes) on the nominal axes a_i, and what the sensing
        element sees, (1 + s_i) ã_i·ω + k_g ã_i·f with ã_i the axis tilted by this seed's
        misalignment, s_i its scale-factor error and f the specific force a_b − g (base
        axes; the gimbal's own accelerations left out)."""
        rot = forward(self.chain, ps.q).joint_rotations
        z = [rot[k] @ self.chain.axes[k] for k in range(self.n)]
        t = ps.t + ps.t_lo
        w = base_rate(self.model, t)[0] + sum(z[k] * ps.qd[k] for k in range(self.n))
        truth = jnp.stack([(rot[-1] @ self.g_axes[i]) @ w for i in range(self.n)])
        if not self.gyro_errors:
            return truth, truth
        axes = [rot[-1] @ self.sensed_axes[i] for i in range(self.n)]
        sensed = jnp.stack([(1.0 + self.scale_err[i]) * (axes[i] @ w) for i in range(self.n)])
        if self.model.sensors.gyro_errors[2]:
            f = -base_gravity(self.model, ps.base_rotation, t)   # a_b − R_bᵀ g, base axes
            sensed = sensed + self.model.sensors.gyro_errors[2] * jnp.stack(
                [axes[i] @ f for i in range(self.n)])
        return truth, sensed

    def init(self, st0) -> tuple[AuxState, AuxSums]:
        """The sensors' state and sums at t = 0 (plant state ``st0``)."""
        zero = jnp.zeros((), self.dtype)
        le_delay = gyro = gyro_delay = gyro_read = None
        if self.has_le:
            le_delay = sens.delay_init(self.d_le, self._load_encoder(st0, 0), jnp)
        if self.has_gyro:
            w0 = self._gyro_truth(st0)[1]
            gyro = sens.gyro_init(w0, jnp)._replace(walk=jnp.zeros(self.n, self.dtype))
            gyro_delay = sens.delay_init(self.d_gy, w0, jnp)
            gyro_read = w0 + self.gyro_p.bias   # the reading before the first sample
        imu = imu_delay = imu_read = None
        if self.has_imu:
            wb0 = base_rate(self.model, st0.t + st0.t_lo)[0]
            imu = sens.gyro_init(wb0, jnp)._replace(walk=jnp.zeros(3, self.dtype))
            imu_delay = sens.delay_init(self.d_imu, wb0, jnp)
            imu_read = wb0 + self.imu_p.bias
        return (AuxState(le_delay, gyro, gyro_delay, gyro_read, imu, imu_delay, imu_read,
                         self._attitude(st0)), AuxSums(zero, zero))

    def step(self, st: AuxState, sums: AuxSums, ps, s, target, dt
             ) -> tuple[AuxState, AuxSums]:
        """After control step s: ps the plant state at its end, target (3,) m base frame."""
        if self.has_le:  # load-side absolute encoder: what it would show of the pointing
            buf, q_le = sens.delay_step(st.le_delay, self._load_encoder(ps, s + 1), jnp)
            cam, los = camera_ray(self.chain, q_le)
            st = st._replace(le_delay=buf)
            sums = sums._replace(le_err=sums.le_err + angle_between(los, target - cam))
        if self.has_gyro:  # payload rate gyro against the true inertial rate
            truth, sensed = self._gyro_truth(ps)
            gz = normal(self.gy_seed, s, (2, self.n), self.dtype)
            gy, reading = sens.gyro_step(self.gyro_p, st.gyro, sensed, gz, dt, jnp)
            buf, reading = sens.delay_step(st.gyro_delay, reading, jnp)
            st = st._replace(gyro=gy, gyro_delay=buf, gyro_read=reading)
            sums = sums._replace(
                gyro_err_sq=sums.gyro_err_sq + jnp.mean(jnp.square(reading - truth)))
        if self.has_imu:  # base IMU against the base's true rate
            wb = base_rate(self.model, ps.t + ps.t_lo)[0]
            z = normal(self.imu_seed, s, (2, 3), self.dtype)
            imu, reading = sens.gyro_step(self.imu_p, st.imu, wb, z, dt, jnp)
            buf, reading = sens.delay_step(st.imu_delay, reading, jnp)
            st = st._replace(imu=imu, imu_delay=buf, imu_read=reading,
                             att_read=self._attitude(ps))
        return st, sums

    def base_rate_reading(self, st: AuxState):
        """ω̂_b (3,) rad/s, base axes: the base IMU's delayed reading, or None without one
        (the controller then takes the base as fixed)."""
        return st.imu_read if self.has_imu else None

    def _attitude(self, ps):
        """The INS's attitude sample: the true R_b off by this seed's constant error
        exp([ε]×) (ε ~ N(0, σ²) per axis); None without a base IMU."""
        if not self.has_imu:
            return None
        from ..model.plant import so3_exp
        return ps.base_rotation @ so3_exp(self.att_err)

    def base_attitude(self, st: AuxState):
        """R̂_b (3, 3): the base attitude the controller reads — the INS's last sample,
        or the identity without a base IMU (a fixed base assumed)."""
        return jnp.eye(3, dtype=self.dtype) if st.att_read is None else st.att_read

    def _axes(self, q_hat):
        """(z_j joint axes, a_i gyro sensitive axes) in base axes at the angles q̂."""
        rot = forward(self.chain, q_hat).joint_rotations
        z = [rot[k] @ self.chain.axes[k] for k in range(self.n)]
        a = [rot[-1] @ self.g_axes[i] for i in range(self.n)]
        return z, a

    def _solve_g(self, z, a, rhs):
        """G⁻¹ rhs with G_ij = a_i·z_j (n × n, smallmat.inv_components)."""
        G_inv = inv_components([[jnp.dot(a[i], z[j]) for j in range(self.n)]
                                for i in range(self.n)])
        return jnp.stack([sum(G_inv[i][j] * rhs[j] for j in range(self.n))
                          for i in range(self.n)])

    def joint_rate(self, st: AuxState, q_hat):
        """The joint rates (n,) rad/s the gyro reading gives at the measured angles q̂:
        ω_g = G(q̂) q̇ + P(q̂) ω_b  with  G_ij = a_i·z_j,  P_i = a_i·ω_b  (a_i the sensitive
        axis i and z_j the joint axes in base axes at q̂), solved for q̇, with ω_b the
        base IMU's reading ω̂_b (none: ω_b taken as 0, a fixed base).  No truth."""
        z, a = self._axes(q_hat)
        w_b = self.base_rate_reading(st)
        rhs = [st.gyro_read[i] if w_b is None else st.gyro_read[i] - jnp.dot(a[i], w_b)
               for i in range(self.n)]
        return self._solve_g(z, a, rhs)

    def hold_rate(self, st: AuxState, q_hat):
        """Δq̇_b (n,) rad/s: the joint rates that hold the line of sight inertially against
        the base's measured rotation, G Δq̇_b + P ω̂_b = 0 (zero payload inertial rate about
        the gyro axes), i.e. Δq̇_b = −G⁻¹ P ω̂_b; None without a base IMU."""
        w_b = self.base_rate_reading(st)
        if w_b is None:
            return None
        z, a = self._axes(q_hat)
        return self._solve_g(z, a, [-jnp.dot(a[i], w_b) for i in range(self.n)])

    def metrics(self, sums: AuxSums, n_steps: int):
        """(load-encoder LOS error deg, gyro RMS error deg/s), NaN where absent."""
        nan = jnp.asarray(jnp.nan, self.dtype)
        le = jnp.rad2deg(sums.le_err / n_steps) if self.has_le else nan
        gy = jnp.rad2deg(jnp.sqrt(sums.gyro_err_sq / n_steps)) if self.has_gyro else nan
        return le, gy
