"""The tune spec (YAML) of ``gimbal-jax tune``, validated by config/schema.py.

Example (``sweeps/tune_stabilised.yaml``)::

    base_config: ../configs/gimbal/two_axis_stabilised.yaml
    parameters: [kp_pos, ki_pos, kp_rate, ki_rate]
    bounds_factor: 20
    optimizer: {name: adam, learning_rate: 0.05, steps: 150, clip_norm: 1.0}
    objective: {uncertainty: 0.2, rho_max: 0.97, rho_reference_hz: 1000}
    validation: {seeds: 8, first_seed: 1000, scenarios: [none, S1, S2, S3]}
    checkpoint_every: 10
"""
from __future__ import annotations

import os
from dataclasses import dataclass

from ..components.stabilised import TUNABLE
from ..config.schema import ConfigError, parse, spec
from .. import limits

OPTIMIZERS = ("adam", "adamw", "sgd", "rmsprop", "adabelief")


@dataclass(frozen=True)
class Optimizer:
    name: str = spec("adam", choices=OPTIMIZERS)
    learning_rate: float = spec(0.05, gt=0, le=10.0)
    steps: int = spec(150, ge=1, le=100_000)
    clip_norm: float = spec(1.0, gt=0, doc="global gradient-norm clip (optax)")


@dataclass(frozen=True)
class Weights:
    s2: float = spec(1.0, ge=0)
    s1: float = spec(1.0, ge=0)
    track: float = spec(1.0, ge=0)
    step: float = spec(1.0, ge=0)


@dataclass(frozen=True)
class Objective:
    uncertainty: float = spec(0.2, ge=0, lt=0.9,
                              doc="+- fraction on rotor inertia, contact stiffness and "
                                  "load inertia (the 8 corners and the nominal plant)")
    rho_max: float = spec(0.97, gt=0, lt=1, doc="spectral-radius limit at rho_reference_hz")
    rho_reference_hz: float = spec(1000.0, gt=0,
                                   doc="the rate rho_max refers to: the limit is on the "
                                       "slowest decay, rho_max^(f_ref / f_control) per step")
    weights: Weights = spec(Weights())
    scale_s2_deg: float = spec(0.01, gt=0, doc="normaliser of the S2 SD")
    scale_s1_deg: float = spec(0.005, gt=0, doc="normaliser of the S1 amplitude")
    scale_track_deg: float = spec(0.001, gt=0, doc="normaliser of the tracking error")
    scale_step_s: float = spec(0.005, gt=0, doc="normaliser of the step's ISE time")
    voltage_fraction: float = spec(0.5, gt=0, le=1,
                                   doc="3 SD of the voltage under noise within this "
                                       "fraction of v_max")
    gain_margin_db: float = spec(6.0, ge=0, le=40.0,
                                 doc="gain margin at the motor voltage, every plant sample "
                                     "(through the disk margin, tune/linear.disk_margin)")
    phase_margin_deg: float = spec(40.0, ge=0, lt=90.0,
                                   doc="phase margin at the motor voltage, every plant sample")
    delay_margin_periods: int = spec(1, ge=0, le=20,
                                     doc="control periods of delay beyond the nominal the "
                                         "loop must stay stable with (rho <= rho_max)")
    margin_f_min_hz: float = spec(2.0, gt=0, doc="lowest frequency of the margin grid")
    margin_points: int = spec(320, ge=16, le=4000,
                              doc="log-spaced frequencies of the margin grid (to 0.98 "
                                  "Nyquist): fine enough to resolve a structural mode")


@dataclass(frozen=True)
class Validation:
    seeds: int = spec(8, ge=2, le=1000)
    first_seed: int = spec(1000, ge=0, doc="fresh seeds: not those of any tuning run")
    scenarios: tuple[str, ...] = spec(("none", "S1", "S2", "S3"), min_items=1)
    trajectories: tuple[str, ...] = spec(("circular",), min_items=1)
    base_profiles: tuple[str, ...] = spec(("none",), min_items=1,
                                          doc="plant.base_motion.kind values to validate on "
                                              "(none, a shipped profile name): the design "
                                              "objective never sees base motion")
    duration_s: float = spec(8.0, gt=0, le=limits.MAX_DURATION_S)
    solver: str = spec("analytic")
    ik_rate_hz: float = spec(50.0, gt=0)
    sine_sweep: bool = spec(True, doc="measure the hand-set, tuned and config margins by sine "
                                      "sweeps through the nonlinear simulator too")

    def __validate__(self, path):
        from ..sim.disturbances import SCENARIOS
        from ..sim.trajectories import TRAJECTORIES
        from ..solvers import REGISTRY
        for key, allowed in (("scenarios", SCENARIOS), ("trajectories", TRAJECTORIES)):
            for i, name in enumerate(getattr(self, key)):
                if name not in allowed:
                    raise ConfigError(f"{path}.{key}[{i}]", f"unknown {key[:-1]} {name!r}; "
                                                            f"expected one of {', '.join(allowed)}")
        from ..config.base_profile import profile_names
        for i, name in enumerate(self.base_profiles):
            if name not in ("none", *profile_names()):
                raise ConfigError(f"{path}.base_profiles[{i}]",
                                  f"unknown base profile {name!r}; expected one of none, "
                                  f"{', '.join(profile_names())}")
        if self.solver not in REGISTRY:
            raise ConfigError(f"{path}.solver", f"unknown solver {self.solver!r}; expected one "
                                                f"of {', '.join(REGISTRY)}")


@dataclass(frozen=True)
class TuneSpec:
    base_config: str = spec(doc="config YAML with controller.kind: stabilised, relative "
                                "to the spec file")
    parameters: tuple[str, ...] = spec(("kp_pos", "ki_pos", "kp_rate", "ki_rate"),
                                       min_items=1, choices=TUNABLE)
    start: str = spec("config", choices=("config", "hand_set"),
                      doc="start from the base config's gains, or from the hand-set design "
                          "rule (sim/controller.default_stab_gains) whatever the config says")
    bounds_factor: float = spec(20.0, gt=1, le=1e4,
                                doc="each gain stays within [g0 / f, g0 * f]")
    optimizer: Optimizer = spec(Optimizer())
    objective: Objective = spec(Objective())
    validation: Validation = spec(Validation())
    baseline_seed: int = spec(0, ge=0, doc="seed of the random-search baseline")
    checkpoint_every: int = spec(10, ge=1)
    description: str = spec("")

    def __validate__(self, path):
        if len(set(self.parameters)) != len(self.parameters):
            raise ConfigError("parameters", f"a parameter is listed twice: {list(self.parameters)}")
        v = self.validation
        n = v.seeds * len(v.scenarios) * len(v.trajectories) * len(v.base_profiles) * 4
        if n > limits.MAX_CASES or n * self.validation.duration_s > limits.MAX_CASE_SECONDS:
            raise ConfigError("validation", f"{n} validation runs × {self.validation.duration_s:g}"
                                            f" s is more than this machine's limits allow")


def load_tune_spec(path: str) -> tuple[TuneSpec, str]:
    """(spec, absolute path of its base config); one ConfigError naming the file otherwise."""
    from ..config.loader import read_yaml
    data = read_yaml(path)
    try:
        sp = parse(TuneSpec, data)
    except ConfigError as e:
        raise e.with_file(path) from None
    base = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), sp.base_config))
    if not os.path.isfile(base):
        raise ConfigError("base_config", f"file not found: {base}", file=path)
    return sp, base
