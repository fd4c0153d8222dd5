"""Base-motion isolation measured through the nonlinear simulator (sine sweeps).

The base rotates sinusoidally about its pitch (y) and yaw (z) axes at once, angle
amplitude θ_b(f) = min(θ_max, ω_max / 2πf) per axis (large enough to stand out of the
loop's own error at rest, small enough in rate for the payload gyro's range), at each
frequency f of :data:`FREQUENCIES_HZ`, while the gimbal
holds an inertially fixed target (the ``step`` trajectory after its step at 0.5 s).
Each frequency is one case of one batch (the base motion is per-case data), beside a
reference case with the base at rest and the same seed (the same sensor noise draws).
The isolation is

    I(f) = RMS_excess / RMS_base,   RMS_excess = √(RMS_f² − RMS_0²)           (I1)

in dB (20 log10), RMS over the LOS error after ``SETTLE_S`` (the step's transient
over), RMS_base = θ_b (the RMS magnitude of the two-axis base angle of amplitude θ_b per
axis).  Where RMS_f does not exceed RMS_0 by 5 % the excess is below what the run
resolves and the figure is reported as a bound (``≤``).  θ_max, ω_max per design:
:data:`AMPLITUDES` (the paper design's error at rest is ~0.7° RMS, so it needs a
larger base motion to be measured at all).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["AMPLITUDES", "FREQUENCIES_HZ", "BASE_ANGLE_DEG", "SETTLE_S", "measure_isolation",
           "isolation_table"]

FREQUENCIES_HZ = (1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0)
BASE_ANGLE_DEG = 1.0       # θ_max, deg
BASE_RATE_DEG_S = 10.0     # ω_max, deg/s
#: (θ_max deg, ω_max deg/s) by design label
AMPLITUDES = {"paper design": (5.0, 100.0), "stabilised design": (1.0, 10.0)}
SETTLE_S = 1.5
DURATION_S = 4.5


def measure_isolation(cfg, freqs=FREQUENCIES_HZ, seeds=(0, 1), solver: str = "hybrid",
                      angle_deg: float = BASE_ANGLE_DEG, rate_deg_s: float = BASE_RATE_DEG_S,
                      duration_s: float = DURATION_S,
                      ik_rate_hz: float = 50.0, chunk_size=None) -> dict:
    """I(f) (I1) of a config's closed loop: {"freq_hz", "iso_db" (len(freqs),) mean over
    seeds of the dB figure, "bound" (bool: a resolution bound), "rms0_deg",
    "excess_deg" (seeds, freqs)}."""
    import dataclasses

    from ..components import base_motion
    from ..components.plant_arrays import BASE_FIELDS
    from ..model.plant import plant_model_from_config
    from ..sim import SimSpec, make_cases, run_batch
    from ..sim.controller import controller_from_config
    from ..sim.loop import sim_controller_keywords
    from ..solvers import get_solver

    dt = 1.0 / cfg.hardware.control_rate_hz
    plant = plant_model_from_config(cfg)
    ctl = controller_from_config(cfg, plant, dt)
    spec = SimSpec(solver=solver, duration_s=duration_s, dt=dt,
                   ik_every=round(cfg.hardware.control_rate_hz / ik_rate_hz), trace_every=1,
                   **sim_controller_keywords(cfg.controller, dt))
    levels = [0.0] + list(freqs)
    cases = make_cases(plant, get_solver(solver).default_params(), scenarios=("none",),
                       trajectories=("step",), seeds=seeds, gains=ctl.gains,
                       predictor=ctl.predictor_params)
    n_s = len(seeds)
    # one row per (level, seed): repeat the seeds' cases for every level
    import jax
    idx = np.tile(np.arange(n_s), len(levels))
    cases = jax.tree.map(lambda x: np.asarray(x)[idx], cases)
    fields = {f: np.asarray(getattr(cases.plant, f)).copy() for f in BASE_FIELDS.values()}
    k = fields["base_amplitude"].shape[-1]
    amp = [min(angle_deg, rate_deg_s / (2 * math.pi * f)) for f in freqs]   # θ_b(f), deg
    for i, f in enumerate(levels):
        theta = math.radians(amp[i - 1]) if i else 0.0
        rate = theta * 2 * math.pi * f            # rate amplitude of angle amplitude θ
        arr = base_motion.sinusoid([0.0, rate, rate], [1.0, max(f, 1.0), max(f, 1.0)], k)
        for name, field in BASE_FIELDS.items():
            fields[field][i * n_s:(i + 1) * n_s] = getattr(arr, name)
    cases = cases._replace(plant=dataclasses.replace(cases.plant, **fields))
    m = run_batch(spec, cases, chunk_size=chunk_size)
    trace = np.asarray(m.trace_deg, np.float64).reshape(len(levels), n_s, -1)
    keep = np.arange(trace.shape[-1]) * dt >= SETTLE_S
    rms = np.sqrt(np.mean(trace[:, :, keep] ** 2, axis=-1))      # (levels, seeds) deg
    rms0 = rms[0]
    ratio = rms[1:] / rms0
    bound = ratio < 1.05
    floor = np.sqrt(np.maximum(1.05 ** 2 - 1.0, 0.0)) * rms0       # what the run resolves
    excess = np.where(bound, floor, np.sqrt(np.maximum(rms[1:] ** 2 - rms0 ** 2, 0.0)))
    iso = 20.0 * np.log10(excess / np.asarray(amp)[:, None])      # (freqs, seeds)
    return {"freq_hz": list(freqs), "iso_db": iso.mean(axis=1).tolist(),
            "iso_db_seeds": iso.T.tolist(), "bound": bound.any(axis=1).tolist(),
            "rms0_deg": rms0.tolist(), "excess_deg": excess.T.tolist(),
            "amplitude_deg": amp, "angle_max_deg": angle_deg, "rate_max_deg_s": rate_deg_s,
            "seeds": list(seeds), "duration_s": duration_s,
            "settle_s": SETTLE_S, "control_rate_hz": cfg.hardware.control_rate_hz}


def isolation_table(results: dict) -> list[str]:
    """Markdown: one row per frequency, one column per design ({label: measure_isolation})."""
    labels = list(results)
    freqs = results[labels[0]]["freq_hz"]
    md = ["| f (Hz) | " + " | ".join(f"{lab} (dB)" for lab in labels) + " |",
          "|---:|" + "---:|" * len(labels)]
    for i, f in enumerate(freqs):
        cells = []
        for lab in labels:
            r = results[lab]
            cells.append(("≤ " if r["bound"][i] else "") + f"{r['iso_db'][i]:.1f}")
        md.append(f"| {f:g} | " + " | ".join(cells) + " |")
    return md
