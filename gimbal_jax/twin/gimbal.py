"""A stepped NumPy gimbal for the device side (no JAX): the plant twin behind an
object with ``step(voltage, dt)`` and ``encoder()``, as a virtual device drives it.

:class:`PlantTwin` runs the full plant twin (:mod:`gimbal_jax.twin.plant`);
:class:`KinematicPlant` has ideal actuators (the joint angle is the clamped
reference), to measure the link and the host loop rather than the gimbal.
"""
from __future__ import annotations

import numpy as np

from ..components.plant_arrays import encoder_decoding_from_arrays
from . import plant as P

__all__ = ["KinematicPlant", "PlantTwin"]


class PlantTwin:
    """The one place that calls the NumPy plant twin (``twin.plant``):
    ``params_from_config``, ``init``, ``step_info``, ``encoder_reading``.

    substeps: optional override of ``plant.substeps`` (fewer is faster and less
    accurate; ``rigid_every`` is reduced to divide it)."""

    def __init__(self, config, q0=None, substeps: int | None = None, seed: int | None = None):
        p = P.params_from_config(config)
        if substeps is not None:
            k = int(substeps)
            p["substeps"] = k
            r = min(int(p.get("rigid_every", 1)), k)
            while k % r:
                r -= 1
            p["rigid_every"] = r
        self.params = p
        self.decoding = encoder_decoding_from_arrays(p)
        self.n = p["origins"].shape[0]
        self.rng = np.random.default_rng(seed) if seed is not None else None
        self.state = P.init(p, np.zeros(self.n) if q0 is None else q0)
        self.voltage = np.zeros(self.n)
        self.current = np.zeros(self.n)

    def step(self, voltage, dt: float):
        self.state, info = P.step_info(self.params, self.state, voltage, np.zeros(self.n), dt)
        self.voltage = np.asarray(info.voltage, float)
        self.current = np.asarray(info.current_mean, float)

    def encoder(self):
        """(counts (n,) int, load angle (n,) rad)."""
        noisy = self.rng if float(np.max(self.params["encoder_noise_counts"])) > 0 else None
        return P.encoder_reading(self.params, self.state, noisy)

    @property
    def q(self):
        return self.state.q

    @property
    def qd(self):
        return self.state.qd

    def counts_to_angle(self, counts):
        """(n,) rad of load angle for (n,) counts (components EncoderDecoding)."""
        return self.decoding.angle(counts)


class KinematicPlant(PlantTwin):
    """Ideal actuators (the joint angle is the clamped reference, no dynamics): a cheap
    stand-in that measures the link and the host loop, not the gimbal."""

    def step(self, voltage, dt: float):
        ref = getattr(self, "ref", None)
        if ref is not None:
            q = np.asarray(ref, float)
            qd = (q - self.state.q) / dt
            self.state = self.state._replace(q=q, qd=qd, theta=q * self.params["gear_ratio"],
                                             omega=qd * self.params["gear_ratio"])
        self.ref = None
        self.voltage = np.asarray(voltage, float)
