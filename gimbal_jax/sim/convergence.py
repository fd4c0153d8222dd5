"""The discretisation-convergence contract (docs/credibility.md#sub-step-convergence).

A closed-loop figure — mean and max LOS error, electrical energy — must not move by
more than 1 % when the plant's sub-step is made 16× finer, on the default plant and
on a harsh one (a light rotor, 3.8e-8 kg·m², on a 10× stiffer mesh: a contact mode
of several kHz).  :func:`convergence_rows` measures it on 6 cases (S1/S2/S3 × 2
seeds, circular target, analytic IK, 2.4 s: into the disturbance window and past S3's
step); ``gimbal-jax bench sim`` prints the table (with the stabilised design on its fixed
base and on the multirotor base profile) and tests/test_convergence.py enforces it
(tests/test_convergence_rows.py the stabilised rows', on one seed and 2.2 s).
"""
from __future__ import annotations

import dataclasses

import jax
import numpy as np

from .batch import make_cases, run_batch
from .loop import SimSpec

CONTRACT_REL = 0.01
#: the harsh variant: rotor inertia (kg·m²) and contact-stiffness factor
HARSH = {"rotor_inertia": 3.8e-8, "stiffness_factor": 10.0}
METRICS = ("los_error_deg", "los_error_max_deg", "los_error_p99_deg", "electrical_energy_J")
#: run length: into the disturbance window and past S3's step at [2.0, 2.1) s
DURATION_S = 2.4


def harsh_plant(plant):
    """The default plant with a light rotor on a stiff mesh."""
    return plant.replace(rotor_inertia=np.full(plant.n_joints, HARSH["rotor_inertia"]),
                         backlash_stiffness=np.asarray(plant.backlash_stiffness)
                         * HARSH["stiffness_factor"])


def convergence_rows(plant, counts, *, duration_s: float = DURATION_S, seeds=(0, 1),
                     chunk: int = 1008) -> list[dict]:
    """Mean LOS error, max LOS error (max over the cases) and mean electrical energy for
    each plant variant (default, harsh) and sub-step count in ``counts``.

    Both variants run in one batch per sub-step count (their differing constants are
    per-case leaves), so each count is one compiled program, not two."""
    from ..solvers import get_solver

    spec = SimSpec(solver="analytic", duration_s=duration_s)
    variants = (("default", plant), ("harsh", harsh_plant(plant)))
    rows = []
    for k in counts:
        parts = [make_cases(dataclasses.replace(pl, substeps=int(k), rigid_every=int(k)),
                            get_solver("analytic").default_params(),
                            scenarios=("S1", "S2", "S3"), trajectories=("circular",),
                            seeds=seeds) for _, pl in variants]
        m = len(parts[0].seed)
        cases = jax.tree.map(lambda *xs: np.concatenate(xs), *parts)
        r = run_batch(spec, cases, chunk_size=chunk)
        for v, (variant, _) in enumerate(variants):
            part = slice(v * m, (v + 1) * m)
            rows.append({"variant": variant, "substeps": int(k), "h_us": 1e3 / k,
                         "los_error_deg": float(np.mean(r.los_error_deg[part])),
                         "los_error_max_deg": float(np.max(r.los_error_max_deg[part])),
                         "los_error_p99_deg": float(np.mean(r.los_error_p99_deg[part])),
                         "electrical_energy_J": float(np.mean(
                             r.electrical_energy_J[part]))})
    order = {v: i for i, (v, _) in enumerate(variants)}
    return sorted(rows, key=lambda r: order[r["variant"]])   # variant-major, as before


def stabilised_convergence_rows(counts, *, duration_s: float = DURATION_S, seeds=(0, 1),
                                chunk: int = 1008, dtype=None) -> list[dict]:
    """The same 6 cases on the stabilised design (configs/gimbal/two_axis_stabilised.yaml:
    4 kHz, its controller and gains, every unmodelled term of the config on) for each
    sub-step count: on its fixed base (variant ``stabilised``) and on the multirotor base
    profile (``stabilised, multirotor``), both in one batch per count.  dtype: the
    plant's and the controller's (default JAX's default float: float32 in the CLI; a
    test under x64 passes float32 to check the bench's program)."""
    from ..base import shipped_path
    from ..config import load_config
    from ..model.plant import plant_model_from_config
    from ..solvers import get_solver
    from .controller import controller_from_config
    from .loop import sim_controller_keywords

    cfg = load_config(shipped_path("configs", "gimbal", "two_axis_stabilised.yaml"))
    plant = plant_model_from_config(cfg, dtype=dtype)
    dt = 1.0 / cfg.hardware.control_rate_hz
    ctl = controller_from_config(cfg, plant, dt)
    spec = SimSpec(solver="analytic", duration_s=duration_s, dt=dt,
                   ik_every=int(round(cfg.hardware.control_rate_hz / 50.0)),
                   **sim_controller_keywords(cfg.controller, dt))
    from ..components.plant_arrays import plant_arrays_from_config
    from ..config.loader import config_variant
    moving = plant_arrays_from_config(config_variant(
        cfg, {("plant", "base_motion", "kind"): "multirotor"}))
    # the profile's fields in the plant's dtype (float64 NumPy arrays from the builder)
    base_fields = {f: np.asarray(moving[f], np.dtype(plant.gravity.dtype))
                   for f in moving if f.startswith("base_")}
    rows = []
    for k in counts:
        pl = dataclasses.replace(plant, substeps=int(k), rigid_every=int(k))
        parts = [make_cases(p, get_solver("analytic").default_params(),
                            scenarios=("S1", "S2", "S3"), trajectories=("circular",),
                            seeds=seeds, gains=ctl.gains, predictor=ctl.predictor_params)
                 for p in (pl, pl.replace(**base_fields))]
        m = len(parts[0].seed)
        cases = jax.tree.map(lambda *xs: np.concatenate(xs), *parts)
        r = run_batch(spec, cases, chunk_size=chunk)
        for v, variant in enumerate(("stabilised", "stabilised, multirotor")):
            part = slice(v * m, (v + 1) * m)
            rows.append({"variant": variant, "substeps": int(k), "h_us": 1e6 * dt / k,
                         "los_error_deg": float(np.mean(r.los_error_deg[part])),
                         "los_error_max_deg": float(np.max(r.los_error_max_deg[part])),
                         "los_error_p99_deg": float(np.mean(r.los_error_p99_deg[part])),
                         "electrical_energy_J": float(np.mean(r.electrical_energy_J[part]))})
    order = {"stabilised": 0, "stabilised, multirotor": 1}
    return sorted(rows, key=lambda r: order[r["variant"]])


def contract(rows: list[dict], base: int, bases: dict | None = None):
    """[(variant, base, {metric: relative change vs 16× base}, within contract)];
    bases: a different base sub-step count per variant (default ``base``)."""
    out = []
    for v in dict.fromkeys(r["variant"] for r in rows):
        base_v = (bases or {}).get(v, base)
        by = {r["substeps"]: r for r in rows if r["variant"] == v}
        if base_v not in by or 16 * base_v not in by:
            continue
        a, b = by[base_v], by[16 * base_v]
        d = {m: abs(a[m] - b[m]) / abs(b[m]) for m in METRICS}
        out.append((v, base_v, d, all(x <= CONTRACT_REL for x in d.values())))
    return out
