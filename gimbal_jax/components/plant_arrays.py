"""Config → plant arrays, once for the JAX plant and the NumPy twin.

:func:`plant_arrays_from_config` turns a validated top-level ``Config`` into the
plant's constants as float64 NumPy arrays, keyed by the field names of
``gimbal_jax.model.plant.PlantModel`` (bodies as ``mass``/``com``/``inertia``);
``model.plant.plant_model_from_config`` wraps them into a ``PlantModel`` and
``twin.plant.params_from_config`` adds the chain's arrays.  JAX-free.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["encoder_scale", "plant_arrays_from_config"]


def plant_arrays_from_config(config) -> dict:
    """Per-joint (n,) arrays, (3,) vectors, scalars and ``substeps``/``rigid_every``
    ints.  Raises ConfigError (``plant.bodies``) when the bodies do not match."""
    g, hw, pl = config.gimbal, config.hardware, config.plant
    n = g.n_joints
    bodies = pl.bodies_for(n)
    m, gh, enc, drv, fr = hw.motor, hw.gearhead, hw.encoder, hw.driver, pl.friction
    full = lambda x: np.full(n, float(x))
    base_on = pl.base_motion.kind == "sinusoid"
    return dict(
        mass=np.array([b.mass_kg for b in bodies], dtype=np.float64),
        com=np.array([b.com_m for b in bodies], dtype=np.float64),
        inertia=np.array([b.inertia_tensor for b in bodies], dtype=np.float64),
        gravity=np.array(pl.gravity_m_s2, dtype=np.float64),
        base_amplitude=np.radians(np.array(pl.base_motion.amplitude_deg_s, dtype=np.float64))
        * base_on,
        base_frequency=np.array(pl.base_motion.frequency_hz, dtype=np.float64),
        resistance=full(m.resistance_ohm), inductance=full(m.inductance_H),
        torque_constant=full(m.torque_constant_Nm_per_A),
        back_emf=full(m.back_emf_V_s_per_rad), rotor_inertia=full(m.rotor_inertia_kg_m2),
        # motor friction from the data sheet's no-load current: τ = k_t I_0
        motor_coulomb=full(m.torque_constant_Nm_per_A * m.no_load_current_A),
        gear_ratio=full(gh.ratio), efficiency=full(gh.efficiency),
        backlash_width=full(math.radians(gh.backlash_deg)),
        backlash_stiffness=full(pl.backlash.stiffness_Nm_per_rad),
        backlash_damping=full(pl.backlash.damping_Nm_s_per_rad),
        viscous=full(fr.viscous_Nm_s_per_rad), coulomb=full(fr.coulomb_Nm),
        stribeck=full(fr.stribeck_Nm), stribeck_velocity=full(fr.stribeck_velocity_rad_s),
        friction_smooth=np.array(1.0 if fr.smooth else 0.0),
        friction_width=np.array(fr.smooth_width_rad_s, dtype=np.float64),
        supply_voltage=full(drv.supply_V), current_limit=full(drv.current_limit_A),
        encoder_counts_per_rev=full(enc.cpr * enc.quadrature),
        encoder_on_motor=full(1.0 if enc.side == "motor" else 0.0),
        encoder_noise_counts=full(enc.noise_counts),
        rated_current=full(m.rated_current_A),
        thermal_r1=full(m.thermal_resistance_winding_housing_K_per_W),
        thermal_r2=full(m.thermal_resistance_housing_ambient_K_per_W),
        thermal_tau1=full(m.thermal_time_constant_winding_s),
        thermal_tau2=full(m.thermal_time_constant_housing_s),
        winding_margin=full(m.max_winding_temperature_C - hw.ambient_temperature_C),
        substeps=int(pl.substeps), rigid_every=pl.rigid_every_resolved,
    )


def encoder_scale(config) -> np.ndarray:
    """rad of load angle per encoder count, (n,), from a config (host side)."""
    hw = config.hardware
    n = config.gimbal.n_joints
    cpr = hw.encoder.cpr * hw.encoder.quadrature
    ratio = hw.gearhead.ratio if hw.encoder.side == "motor" else 1.0
    return np.full(n, 2 * math.pi / cpr / ratio)
