"""Sweep specifications (``sweeps/*.yaml``): validated like every config.

A spec names a base config, solvers, scenarios, trajectories, seeds, the
simulation settings and *axes* over parameters, combined as a full grid or
zipped.  Parameter names carry their namespace:

==================  =======================================================
``solver.X``        static solver option (factory keyword: ``pop_size``,
                    ``generations``, ``polish_steps``, ``strategy`` …) — a new
                    compiled group per value
``params.X.Y``      continuous solver parameter (field path in the solver's
                    params pytree: ``params.F``, ``params.de.F``, ``params.spread``)
``gains.X``         controller gain (all joints): ``gains.kp_pos`` …
``plant.X``         plant constant in SI units (all joints): ``plant.backlash_width``
``case.X``          ``case.distance`` (m) or ``case.disturbance_scale``
``sim.X``           static simulation option: ``sim.prediction``, ``sim.ik_rate_hz``,
                    ``sim.delay_steps``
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
from ..names import PREDICTOR_CHOICES
from ..config.loader import read_yaml
from ..config.schema import ConfigError, parse, spec, to_dict

NAMESPACES = ("solver", "params", "gains", "plant", "case", "sim")
SIM_KEYS = ("prediction", "ik_rate_hz", "delay_steps")
CASE_KEYS = ("distance", "disturbance_scale")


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
    param: str = spec(doc="namespaced parameter name, e.g. params.de.F")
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
        if ns not in NAMESPACES or "." not in self.param:
            raise ConfigError(f"{path}.param", f"expected '<namespace>.<name>' with namespace one "
                                               f"of {', '.join(NAMESPACES)}, found {self.param!r}")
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
