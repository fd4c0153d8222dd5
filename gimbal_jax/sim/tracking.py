"""The target tracker: the target position the IK reads at each IK update.

``ideal`` (``Sensors.tracker`` empty): the true target at the IK time t_k, in the base
frame of the true attitude — the paper's setting, no latency.

``camera``: frames captured at t_m = m / f_tr (frame rate f_tr), delivered L frames
later; at t_k the newest delivered frame is

    m = ⌊t_k f_tr⌋ − L                                                     (K1)

Each frame measures the target's direction with a centroid noise of σ rad per image
axis (σ = noise_px · pitch / focal): the point is displaced by σ·r·n, n ~ N(0, I₃) from
the frame's own hash stream (the component along the line of sight leaves the
direction unchanged), r the target distance.  The tracker extrapolates the last two
frames linearly to t_k,

    p̂(t_k) = p_m + (p_m − p_{m−1}) (t_k − t_m) f_tr                          (K2)

and the host rotates it into the current base frame with the base IMU (modelled as
exact over the latency; its errors act through the inertial hold, sim/sensing.py).
The target is lost when the angle between the camera's line of sight and the target
exceeds half the field of view: the IK then coasts on its predictor and the period is
counted (``track_lost_fraction``).
"""
from __future__ import annotations

from typing import NamedTuple

import jax.numpy as jnp

from ..model.geometry import angle_between, camera_ray
from ..model.smallmat import matvec
from ..solvers.rng import normal
from .trajectories import target_point

__all__ = ["TargetReading", "target_reading", "TRACKER_STREAM"]

#: hash-RNG stream offset of the tracker's per-frame noise (stream = offset + frame)
TRACKER_STREAM = 1 << 26


class TargetReading(NamedTuple):
    """What the IK reads at t_k: the target (3,) m in the base frame, and whether the
    tracker sees it (() bool; always True for the ideal tracker)."""

    point: jnp.ndarray
    valid: jnp.ndarray


def target_reading(tracker: tuple, case, plant_state, t_k, phase, seed) -> TargetReading:
    """The target the IK reads at t_k (s): ideal or camera (module docstring, K1–K2).
    tracker: ``Sensors.tracker``; case: the run's Case; plant_state: the plant at t_k (the
    sensor model's input: the camera's pose for the field of view, the base attitude);
    phase (s): the trajectory's phase; seed: the case's uint32 seed."""
    rot_t = plant_state.base_rotation.T
    truth = target_point(case.trajectory, t_k + phase, case.distance)
    if not tracker:
        return TargetReading(matvec(rot_t, truth), jnp.asarray(True))
    rate, latency, sigma, half_fov = tracker
    dtype = t_k.dtype
    m = jnp.floor(t_k * rate + 1e-6).astype(jnp.int32) - latency         # (K1)

    def frame(i):
        t_i = i.astype(dtype) / rate
        noise = normal(seed, TRACKER_STREAM + i, (3,), dtype)
        return t_i, target_point(case.trajectory, t_i + phase, case.distance) \
            + (sigma * case.distance) * noise

    t_m, p_m = frame(m)
    _, p_1 = frame(m - 1)
    p_hat = p_m + (p_m - p_1) * ((t_k - t_m) * rate)                       # (K2)
    cam, los = camera_ray(case.plant.chain, plant_state.q)
    seen = angle_between(los, matvec(rot_t, truth) - cam) <= half_fov
    return TargetReading(matvec(rot_t, p_hat), seen)
