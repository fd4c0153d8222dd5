"""Sweep specifications (``sweeps/*.yaml``): validated like every config.

A spec names a base config, solvers, scenarios, trajectories, seeds, the
simulation settings and *axes* over parameters, combined as a full grid or
zipped.  An axis is written as the **config key** it changes, in the config's
units (:data:`CONFIG_AXES`: ``hardware.gearhead.backlash_deg``,
``controller.predictor``, ``controller.gains.kp_pos`` …), each value validated by
the config schema with the base config around it; or in one of the sweep's own
namespaces:

==================  =======================================================
``solver.X``        static solver option (factory keyword: ``pop_size``,
                    ``generations``, ``polish_steps``, ``strategy`` …) — a new
                    compiled group per value
``params.X.Y``      continuous solver parameter (field path in the solver's
                    params pytree: ``params.F``, ``params.de.F``, ``params.spread``)
``case.X``          ``case.distance`` (m) or ``case.disturbance_scale``
``sim.X``           static simulation option of the spec: ``sim.ik_rate_hz``,
                    ``sim.delay_steps``
``plant.X``         internal plant field in SI units (all joints); deprecated where
                    a config key sets it (:data:`DEPRECATED`), like ``gains.X`` (→
                    ``controller.gains.X``) and ``sim.prediction`` (→
                    ``controller.predictor``): they work for one release more and
                    say so on stderr
==================  =======================================================

An axis gives ``values`` (a list), ``range`` [start, stop, num] (linear),
``log_range`` [start, stop, num] (geometric) or ``random`` {low, high, n, seed,
log}.  An axis applies to the solvers whose parameters contain it (or to the
solvers it lists); the grid is formed per solver over its applicable axes.
"""
from __future__ import annotations

import hashlib
import json
import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import limits
from ..components.plant_arrays import BASE_FIELDS
from ..names import PREDICTOR_CHOICES
from ..config.loader import read_yaml
from ..config.schema import ConfigError, parse, spec, to_dict

NAMESPACES = ("solver", "params", "gains", "plant", "case", "sim")
SIM_KEYS = ("prediction", "ik_rate_hz", "delay_steps")
CASE_KEYS = ("distance", "disturbance_scale")
#: the config file's top-level sections (config/root.py): an axis under one of them is a
#: config key
CONFIG_ROOTS = ("gimbal", "hardware", "plant", "controller", "checks")


@dataclass(frozen=True)
class AxisTarget:
    """What an axis written as a config key changes in a case.

    kind: ``plant`` (PlantModel fields, from the base config with the key set, through
    the config → plant builder components/plant_arrays.py, so derived fields follow:
    k_t also sets the motor friction k_t·I₀), ``gains`` (a controller gain, every joint),
    ``predictor`` (a setpoint-predictor parameter, every joint) or ``sim`` (a static
    SimSpec keyword: a compiled group per value); fields: the internal fields; unit:
    the config key's unit (the axis's values are in it)."""

    kind: str
    fields: tuple
    unit: str


def _plant(unit: str, *fields: str) -> AxisTarget:
    return AxisTarget("plant", fields, unit)


_M, _G, _E, _D, _F, _B = ("hardware.motor.", "hardware.gearhead.", "hardware.encoder.",
                          "hardware.driver.", "plant.friction.", "plant.backlash.")
#: units of the controller gains (components/controller.Gains, components/stabilised.
#: StabGains)
GAIN_UNITS = {"kp_pos": "1/s", "ki_pos": "1/s²", "kp_vel": "V·s/rad", "ki_vel": "V/rad",
              "k_ff": "–", "k_emf": "–", "vel_filter_hz": "Hz", "omega_max": "rad/s",
              "v_max": "V", "kp_rate": "1/s", "ki_rate": "1/s²", "k_acc": "–", "dob_hz": "Hz",
              "k_grav": "–", "k_fric": "–", "inertia_n": "kg·m²", "coulomb_n": "N·m",
              "viscous_n": "N·m·s/rad", "fric_width": "rad/s", "ref_hz": "Hz",
              "accel_max": "rad/s²"}

#: The one table of sweepable config keys: config key → what it changes in a case
#: (tests/test_sweep_axes.py checks each plant key against plant_arrays_from_config).
CONFIG_AXES: dict[str, AxisTarget] = {
    _G + "backlash_deg": _plant("deg", "backlash_width"),
    _G + "ratio": _plant("–", "gear_ratio"),
    _G + "efficiency": _plant("–", "efficiency"),
    _M + "resistance_ohm": _plant("Ω", "resistance"),
    _M + "inductance_H": _plant("H", "inductance"),
    _M + "torque_constant_Nm_per_A": _plant("N·m/A", "torque_constant", "motor_coulomb"),
    _M + "back_emf_V_s_per_rad": _plant("V·s/rad", "back_emf"),
    _M + "rotor_inertia_kg_m2": _plant("kg·m²", "rotor_inertia"),
    _M + "no_load_current_A": _plant("A", "motor_coulomb"),
    _M + "rated_current_A": _plant("A", "rated_current"),
    _M + "thermal_resistance_winding_housing_K_per_W": _plant("K/W", "thermal_r1"),
    _M + "thermal_resistance_housing_ambient_K_per_W": _plant("K/W", "thermal_r2"),
    _M + "thermal_time_constant_winding_s": _plant("s", "thermal_tau1"),
    _M + "thermal_time_constant_housing_s": _plant("s", "thermal_tau2"),
    _M + "max_winding_temperature_C": _plant("°C", "winding_margin"),
    "hardware.ambient_temperature_C": _plant("°C", "winding_margin"),
    _E + "cpr": _plant("counts/rev", "encoder_counts_per_rev"),
    _E + "quadrature": _plant("–", "encoder_counts_per_rev"),
    _E + "noise_counts": _plant("counts", "encoder_noise_counts"),
    _E + "side": _plant("–", "encoder_on_motor"),
    _D + "supply_V": _plant("V", "supply_voltage"),
    _D + "current_limit_A": _plant("A", "current_limit"),
    _F + "viscous_Nm_s_per_rad": _plant("N·m·s/rad", "viscous"),
    _F + "coulomb_Nm": _plant("N·m", "coulomb"),
    _F + "stribeck_Nm": _plant("N·m", "stribeck"),
    _F + "stribeck_velocity_rad_s": _plant("rad/s", "stribeck_velocity"),
    _F + "smooth_width_rad_s": _plant("rad/s", "friction_width"),
    _B + "stiffness_Nm_per_rad": _plant("N·m/rad", "backlash_stiffness"),
    _B + "damping_Nm_s_per_rad": _plant("N·m·s/rad", "backlash_damping"),
    "plant.structural_mode.present": _plant("–", "backlash_stiffness", "backlash_damping"),
    "plant.structural_mode.frequency_hz": _plant("Hz", "backlash_stiffness", "backlash_damping"),
    "plant.structural_mode.damping_ratio": _plant("–", "backlash_damping"),
    "plant.cable.stiffness_Nm_per_rad": _plant("N·m/rad", "cable_stiffness"),
    "plant.cable.hysteresis_Nm": _plant("N·m", "coulomb"),
    _M + "cogging_Nm": _plant("N·m", "cogging_amplitude"),
    _E + "eccentricity_arcsec": _plant("arcsec", "encoder_eccentricity"),
    # the base's motion: none, sinusoid, a profile name or file (config/base_profile.py)
    "plant.base_motion.kind": _plant("–", *(f for f in BASE_FIELDS.values()
                                            if not f.endswith("_phase"))),   # phases: drawn
    "controller.predictor": AxisTarget("sim", ("prediction",), "–"),
    "controller.computation_delay_s": AxisTarget("sim", ("control_delay_steps",), "s"),
    **{f"controller.predictor_params.{k}": AxisTarget("predictor", (k,), "–")
       for k in ("alpha", "beta", "tracking_index")},
    **{f"controller.gains.{k}": AxisTarget("gains", (k,), u) for k, u in GAIN_UNITS.items()},
}

#: old sweep names → the config key that replaces them (one release more; a note on
#: stderr).  The old name keeps its old meaning and unit (SI: plant.backlash_width in rad).
DEPRECATED: dict[str, str] = {
    **{f"plant.{t.fields[0]}": k for k, t in CONFIG_AXES.items()
       if t.kind == "plant" and k not in (_M + "no_load_current_A", _E + "quadrature",
                                          "hardware.ambient_temperature_C")},
    **{f"gains.{k}": f"controller.gains.{k}" for k in GAIN_UNITS},
    "sim.prediction": "controller.predictor",
}
#: SI units of the old plant.X names (and the spec's own sim.X / case.X)
OLD_UNITS = {"plant.backlash_width": "rad", "plant.encoder_counts_per_rev": "counts/rev",
             "plant.winding_margin": "K", "plant.motor_coulomb": "N·m",
             "plant.encoder_on_motor": "–", "sim.ik_rate_hz": "Hz", "sim.delay_steps": "IK steps",
             "case.distance": "m", "case.disturbance_scale": "–", "sim.prediction": "–"}
#: what to say beside a deprecated name whose replacement means more, or another unit
_DEPRECATED_EXTRA = {
    "plant.backlash_width": "values in deg, not rad",
    "plant.torque_constant": "which also sets the motor friction k_t·I₀, as the config does",
    "plant.encoder_counts_per_rev": "counts per cycle, before quadrature",
    "plant.winding_margin": "the temperature limit in °C, not the margin over ambient in K",
    "plant.encoder_on_motor": "values 'motor' or 'load', not 1 or 0",
    "plant.friction_width": "",
}


def axis_target(param: str) -> AxisTarget | None:
    """The :class:`AxisTarget` of an axis written as a config key, else None."""
    return CONFIG_AXES.get(param)


def axis_unit(param: str) -> str:
    """The unit an axis's values are written in ("" where none is known: solver options)."""
    t = CONFIG_AXES.get(param)
    if t is not None:
        return t.unit
    if param in OLD_UNITS:
        return OLD_UNITS[param]
    new = DEPRECATED.get(param)
    if new is not None and param.startswith("plant."):
        return CONFIG_AXES[new].unit     # the same SI unit (only the listed ones differ)
    if param.startswith("gains."):
        return GAIN_UNITS.get(param[6:], "")
    return ""


def deprecation_note(param: str) -> str | None:
    """The one-line note for a deprecated axis name, else None."""
    new = DEPRECATED.get(param)
    if new is None:
        return None
    extra = _DEPRECATED_EXTRA.get(param, "")
    unit = CONFIG_AXES[new].unit
    return (f"{param!r} is deprecated (it works for one release more): write {new!r}, the "
            f"config's key, in its unit ({unit}{'; ' + extra if extra else ''})")


_NOTED: set = set()


def _shipped(path: str) -> bool:
    """Is ``path`` one of the shipped sweeps/ specs?  Their old names stay until the
    committed report folders made from them are recomputed (their text is hashed)."""
    from ..base import shipped_path
    try:
        return os.path.samefile(os.path.dirname(os.path.abspath(path)), shipped_path("sweeps"))
    except OSError:
        return False


def note_deprecated(sp: "SweepSpec", path: str, stream=None) -> list[str]:
    """Write one line on stderr per deprecated axis name of ``sp`` (once per process and
    file; none for the shipped specs); returns the lines."""
    import sys

    out = []
    for i, ax in enumerate(sp.axes):
        note = deprecation_note(ax.param)
        key = (os.path.abspath(path), i, ax.param)
        if note is None or key in _NOTED or _shipped(path):
            continue
        _NOTED.add(key)
        line = f"gimbal-jax: note: {os.fspath(path)}: axes[{i}].param: {note}"
        print(line, file=sys.stderr if stream is None else stream, flush=True)
        out.append(line)
    return out


@dataclass(frozen=True)
class RandomAxis:
    low: float = spec()
    high: float = spec()
    n: int = spec(gt=0, le=limits.MAX_CASES)
    seed: int = spec(0)
    log: bool = spec(False)

    def __validate__(self, path):
        if not self.low < self.high:
            raise ConfigError(path, f"expected low < high, found {self.low} and {self.high}")
        if self.log and self.low <= 0:
            raise ConfigError(f"{path}.low", f"expected a positive value for log draws, found {self.low}")


@dataclass(frozen=True)
class Axis:
    param: str = spec(doc="a config key (hardware.gearhead.backlash_deg) or a "
                          "namespaced parameter (params.de.F)")
    values: tuple[Any, ...] | None = spec(None)
    range: tuple[float, ...] | None = spec(None, length=3)
    log_range: tuple[float, ...] | None = spec(None, length=3)
    random: RandomAxis | None = spec(None)
    solvers: tuple[str, ...] | None = spec(None, doc="restrict the axis to these solvers")

    def __validate__(self, path):
        given = [k for k in ("values", "range", "log_range", "random") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ConfigError(path, f"expected exactly one of values, range, log_range, random; "
                                    f"found {', '.join(given) or 'none'}")
        ns = self.param.split(".", 1)[0]
        if ns not in NAMESPACES + CONFIG_ROOTS or "." not in self.param:
            import difflib
            known = list(CONFIG_AXES) + list(DEPRECATED)
            hint = difflib.get_close_matches(self.param, known, n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ConfigError(f"{path}.param", f"expected a config key (e.g. "
                                               f"'hardware.gearhead.backlash_deg', "
                                               f"'controller.predictor') or '<namespace>.<name>' "
                                               f"with namespace one of {', '.join(NAMESPACES)}, "
                                               f"found {self.param!r}{extra}")
        for key in ("range", "log_range"):
            r = getattr(self, key)
            if r is not None:
                if not float(r[2]).is_integer() or not 1 <= r[2] <= limits.MAX_CASES:
                    raise ConfigError(f"{path}.{key}", f"expected [start, stop, num] with an integer "
                                                       f"num from 1 to {limits.MAX_CASES}, "
                                                       f"found {list(r)}")
                if key == "log_range" and (r[0] <= 0 or r[1] <= 0):
                    raise ConfigError(f"{path}.{key}", f"expected positive bounds, found {list(r)}")
        if self.values is not None and len(self.values) == 0:
            raise ConfigError(f"{path}.values", "expected at least one value")

    def points(self) -> list:
        if self.values is not None:
            return list(self.values)
        if self.range is not None:
            return [float(v) for v in np.linspace(self.range[0], self.range[1], int(self.range[2]))]
        if self.log_range is not None:
            return [float(v) for v in np.geomspace(self.log_range[0], self.log_range[1],
                                                   int(self.log_range[2]))]
        r = self.random
        rng = np.random.default_rng(r.seed)
        if r.log:
            return [float(v) for v in np.exp(rng.uniform(np.log(r.low), np.log(r.high), r.n))]
        return [float(v) for v in rng.uniform(r.low, r.high, r.n)]


@dataclass(frozen=True)
class Simulation:
    duration_s: float = spec(8.0, gt=0, le=limits.MAX_DURATION_S)
    ik_rate_hz: float = spec(50.0, gt=0)
    prediction: str | None = spec(None, choices=PREDICTOR_CHOICES,
                           doc="setpoint predictor; default: the base config's "
                               "controller.predictor")
    delay_steps: int = spec(0, ge=0, le=1)


@dataclass(frozen=True)
class SweepSpec:
    base_config: str = spec(doc="config YAML, relative to the spec file")
    solvers: tuple[str, ...] = spec(min_items=1)
    scenarios: tuple[str, ...] = spec(("S1",), min_items=1)
    trajectories: tuple[str, ...] = spec(("circular",), min_items=1)
    seeds: Any = spec(10, doc="a count N (seeds 0..N-1) or a list of seeds")
    simulation: Simulation = spec(Simulation())
    axes: tuple[Axis, ...] = spec(())
    mode: str = spec("grid", choices=("grid", "zip"))
    chunk_size: int = spec(256, gt=0, le=limits.MAX_CHUNK)
    description: str = spec("")

    def __validate__(self, path):
        from ..sim.disturbances import SCENARIOS
        from ..sim.trajectories import TRAJECTORIES
        from ..solvers import REGISTRY

        for key, allowed in (("solvers", tuple(REGISTRY)), ("scenarios", SCENARIOS),
                             ("trajectories", TRAJECTORIES)):
            for i, name in enumerate(getattr(self, key)):
                if name not in allowed:
                    import difflib
                    hint = difflib.get_close_matches(name, allowed, n=1)
                    extra = f" (did you mean {hint[0]!r}?)" if hint else ""
                    raise ConfigError(f"{key}[{i}]", f"unknown {key[:-1]} {name!r}{extra}; "
                                                     f"expected one of {', '.join(allowed)}")
        s = self.seeds
        if isinstance(s, bool) or not (isinstance(s, int) and s > 0 or (
                isinstance(s, (list, tuple)) and s and all(
                    isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in s))):
            raise ConfigError("seeds", f"expected a positive count or a list of non-negative "
                                       f"integers, found {s!r}")
        if isinstance(s, (list, tuple)) and max(s) > limits.MAX_SEED:
            raise ConfigError("seeds", f"expected seeds from 0 to {limits.MAX_SEED}, found "
                                       f"{max(s)}")
        if (s if isinstance(s, int) else len(s)) > limits.MAX_SEEDS:
            raise ConfigError("seeds", f"expected at most {limits.MAX_SEEDS} seeds, found "
                                       f"{s if isinstance(s, int) else len(s)}")
        if self.mode == "zip" and self.axes:
            lens = {len(a.points()) for a in self.axes}
            if len(lens) > 1:
                raise ConfigError("axes", f"mode zip needs axes of equal length, found lengths "
                                          f"{sorted(lens)}")

    @property
    def seed_list(self) -> list[int]:
        return list(range(self.seeds)) if isinstance(self.seeds, int) else list(self.seeds)


def load_spec(path: str) -> tuple[SweepSpec, str]:
    """Load and validate a sweep spec; returns (spec, absolute base-config path)."""
    data = read_yaml(path)
    try:
        sp = parse(SweepSpec, data)
    except ConfigError as e:
        raise e.with_file(os.fspath(path)) from None
    base = sp.base_config
    if not os.path.isabs(base):
        base = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(path)), base))
    if not os.path.exists(base):
        raise ConfigError("base_config", f"file {base} not found", file=os.fspath(path))
    return sp, base


def spec_fingerprint(sp: SweepSpec, base_config_text: str, precision: str = "float32") -> str:
    """sha256 of the spec, the base config's text and (when not the default float32) the
    precision: a resumed sweep must match it, so float32 and float64 chunks never mix."""
    doc = {"spec": to_dict(sp), "base": base_config_text}
    if precision != "float32":
        doc["precision"] = precision
    blob = json.dumps(doc, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()
