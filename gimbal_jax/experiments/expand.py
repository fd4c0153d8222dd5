"""Expanding a sweep spec into groups of cases with one static shape each.

A *group* is one (solver, static solver options, SimSpec): one compilation.
Inside a group, case rows differ only in continuous values (solver params,
gains, plant constants, case fields), scenario, trajectory and seed.  Row
order is deterministic (solver, static combination, continuous combination,
scenario, trajectory, seed — seed innermost), so a resumed sweep recomputes
exactly the same chunks.
"""
from __future__ import annotations

import dataclasses
import inspect
import itertools
from typing import Any

import numpy as np

from ..config.schema import ConfigError
from .spec import CASE_KEYS, SIM_KEYS, SweepSpec


@dataclasses.dataclass
class Group:
    index: int
    solver: str
    static: dict            # solver factory keywords
    sim: dict               # SimSpec keywords
    rows: list[dict]        # one per case: scenario, trajectory, seed, <param>: value

    @property
    def label(self) -> str:
        parts = [self.solver] + [f"{k}={v}" for k, v in sorted(self.static.items())]
        parts += [f"sim.{k}={v}" for k, v in sorted(self.sim.items())
                  if k in ("prediction", "ik_every", "delay_steps")]
        return " ".join(parts)


def _factory_keywords(name: str) -> set[str]:
    from ..solvers import REGISTRY

    return set(inspect.signature(REGISTRY[name]).parameters)


def _has_path(tree: Any, path: list[str]) -> bool:
    for p in path:
        if not hasattr(tree, "_fields") or p not in tree._fields:
            return False
        tree = getattr(tree, p)
    return True


def applies(axis, solver: str) -> bool:
    """Does this axis parameterise ``solver``?"""
    from ..solvers import get_solver

    if axis.solvers is not None:
        return solver in axis.solvers
    ns, name = axis.param.split(".", 1)
    if ns == "solver":
        return name in _factory_keywords(solver)
    if ns == "params":
        return _has_path(get_solver(solver).default_params(), name.split("."))
    return True


def check_axes(sp: SweepSpec, n_joints: int, controller_kind: str = "cascaded_pi") -> None:
    """Every axis must name a real parameter of at least one listed solver."""
    from ..model.plant import PlantModel
    from ..sim.controller import gain_fields
    from ..solvers import get_solver

    plant_fields = {f.name for f in dataclasses.fields(PlantModel)} - {
        "chain", "bodies", "substeps", "rigid_every", "sensors"}  # structure: base config
    for i, ax in enumerate(sp.axes):
        where = f"axes[{i}].param"
        ns, name = ax.param.split(".", 1)
        fields = gain_fields(controller_kind)
        if ns == "gains" and name not in fields:
            raise ConfigError(where, f"unknown gain {name!r} of the {controller_kind} controller; "
                                     f"expected one of {', '.join(fields)}")
        if ns == "plant" and name not in plant_fields:
            raise ConfigError(where, f"unknown plant constant {name!r}; expected one of "
                                     f"{', '.join(sorted(plant_fields))}")
        if ns == "case" and name not in CASE_KEYS:
            raise ConfigError(where, f"expected case.distance or case.disturbance_scale, found {ax.param!r}")
        if ns == "sim" and name not in SIM_KEYS:
            raise ConfigError(where, f"expected one of {', '.join('sim.' + k for k in SIM_KEYS)}, "
                                     f"found {ax.param!r}")
        if ax.solvers is not None:
            for j, s in enumerate(ax.solvers):
                if s not in sp.solvers:
                    raise ConfigError(f"axes[{i}].solvers[{j}]", f"{s!r} is not one of the sweep's "
                                                                 f"solvers {list(sp.solvers)}")
        if ns in ("solver", "params"):
            ok = [s for s in sp.solvers if applies(dataclasses.replace(ax, solvers=None), s)]
            targets = ax.solvers or sp.solvers
            bad = [s for s in targets if s not in ok]
            if ax.solvers is not None and bad:
                raise ConfigError(where, f"{ax.param!r} is not a parameter of {', '.join(bad)}")
            if not ok:
                hint = ""
                if ns == "params":
                    dp = get_solver(sp.solvers[0]).default_params()
                    fields = getattr(dp, "_fields", ()) or ("none",)
                    hint = f"; {sp.solvers[0]}'s params are {', '.join(fields)}"
                raise ConfigError(where, f"{ax.param!r} is a parameter of none of the solvers "
                                         f"{list(sp.solvers)}{hint}")
        numeric = ns in ("params", "gains", "plant", "case") or ax.param == "sim.ik_rate_hz"
        for j, v in enumerate(ax.values or ()):
            # one value per case: a numeric one is set on every joint alike (build_cases),
            # so a list (a per-joint vector, a nested list) has no lane to go to
            if isinstance(v, tuple) or numeric and (isinstance(v, bool)
                                                    or not isinstance(v, (int, float))):
                shown = list(v) if isinstance(v, tuple) else v
                what = (f"a number for {ax.param} (one value per case, set on every joint "
                        f"alike)" if numeric else f"a single value for {ax.param}, not a list")
                raise ConfigError(f"axes[{i}].values[{j}]", f"expected {what}, found {shown!r}")
        if ns == "solver":
            from .. import limits

            hi = limits.SOLVER_STATIC_MAX.get(name)
            for v in ax.points() if hi is not None else ():
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= hi:
                    raise ConfigError(where, f"value {v!r}: expected {name} from 0 to {hi}")
            for v in ax.points():
                try:
                    get_solver(ax.solvers[0] if ax.solvers else
                               next(s for s in sp.solvers if applies(ax, s)), **{name: v})
                except (TypeError, ValueError) as e:
                    raise ConfigError(where, f"value {v!r}: {e}") from None


def _combos(axes, mode: str) -> list[dict]:
    if not axes:
        return [{}]
    pts = [a.points() for a in axes]
    if mode == "zip":
        return [dict(zip([a.param for a in axes], vals)) for vals in zip(*pts)]
    return [dict(zip([a.param for a in axes], vals)) for vals in itertools.product(*pts)]


def count_cases(sp: SweepSpec) -> int:
    """The sweep's case count, without building a row; more than ``limits.MAX_CASES``
    cases, or ``limits.MAX_CASE_SECONDS`` simulated seconds, is a ConfigError."""
    from .. import limits

    per_combo = len(sp.scenarios) * len(sp.trajectories) * len(sp.seed_list)
    total = 0
    for solver in sp.solvers:
        lens = [len(a.points()) for a in sp.axes if applies(a, solver)]
        combos = (min(lens) if sp.mode == "zip" else int(np.prod(lens, dtype=object))) \
            if lens else 1
        total += combos * per_combo
    if total > limits.MAX_CASES:
        raise ConfigError("", f"the sweep has {total} cases, more than the maximum "
                          f"{limits.MAX_CASES}; use fewer seeds or axis points")
    if total * sp.simulation.duration_s > limits.MAX_CASE_SECONDS:
        raise ConfigError("simulation.duration_s",
                          f"{total} cases × {sp.simulation.duration_s:g} s = "
                          f"{total * sp.simulation.duration_s:g} simulated seconds, more than "
                          f"the maximum {limits.MAX_CASE_SECONDS}; use fewer cases or a "
                          f"shorter duration")
    return total


def expand(sp: SweepSpec, control_rate_hz: float, n_joints: int, controller=None
           ) -> list[Group]:
    """All groups of the sweep, in their deterministic order.  controller: the base
    config's ``controller:`` section (kind, predictor, computation delay)."""
    from ..config.controller import Controller
    from ..sim.loop import sim_controller_keywords

    controller = controller or Controller()
    check_axes(sp, n_joints, controller.kind)
    base_sim = {"duration_s": sp.simulation.duration_s, "dt": 1.0 / control_rate_hz,
                "ik_every": _ik_every(sp.simulation.ik_rate_hz, control_rate_hz),
                "delay_steps": sp.simulation.delay_steps,
                **sim_controller_keywords(controller, 1.0 / control_rate_hz)}
    if sp.simulation.prediction is not None:
        base_sim["prediction"] = sp.simulation.prediction
    count_cases(sp)
    groups: list[Group] = []
    for solver in sp.solvers:
        axes = [a for a in sp.axes if applies(a, solver)]
        by_static: dict[tuple, Group] = {}
        for combo in _combos(axes, sp.mode):
            static = {k.split(".", 1)[1]: v for k, v in combo.items() if k.startswith("solver.")}
            sim = dict(base_sim)
            for k, v in combo.items():
                if k == "sim.ik_rate_hz":
                    sim["ik_every"] = _ik_every(float(v), control_rate_hz)
                elif k.startswith("sim."):
                    sim[k[4:]] = v
            key = (tuple(sorted(static.items())), tuple(sorted(sim.items())))
            grp = by_static.get(key)
            if grp is None:
                grp = by_static[key] = Group(len(groups) + len(by_static), solver, static, sim, [])
            cont = {k: v for k, v in combo.items()}
            for sc in sp.scenarios:
                for tr in sp.trajectories:
                    for seed in sp.seed_list:
                        grp.rows.append({"solver": solver, "scenario": sc, "trajectory": tr,
                                         "seed": int(seed), **cont})
        groups.extend(by_static.values())
    for i, g in enumerate(groups):
        g.index = i
        _check_sim(g.sim)
    return groups


def _check_sim(sim: dict) -> None:
    """A group's simulation settings must make a valid SimSpec: a duration of a whole
    number of IK periods, at least one (else the run would fail after the planning)."""
    from ..sim.loop import SimSpec

    steps = round(sim["duration_s"] / sim["dt"])
    if steps < sim["ik_every"]:
        raise ConfigError("simulation.duration_s",
                          f"expected at least one IK period ({sim['ik_every'] * sim['dt']:g} "
                          f"s), found {sim['duration_s']:g}")
    try:
        SimSpec(**sim)
    except (TypeError, ValueError) as e:
        raise ConfigError("simulation", str(e)) from None


def _ik_every(rate_hz: float, control_rate_hz: float) -> int:
    k = control_rate_hz / rate_hz
    if abs(k - round(k)) > 1e-9 or round(k) < 1:
        raise ConfigError("simulation.ik_rate_hz", f"expected a rate dividing the control rate "
                                                   f"{control_rate_hz:g} Hz, found {rate_hz:g}")
    return int(round(k))


# ----------------------------------------------------------------------------- cases

def _set_path(tree, path: list[str], value):
    if len(path) == 1:
        return tree._replace(**{path[0]: value})
    return tree._replace(**{path[0]: _set_path(getattr(tree, path[0]), path[1:], value)})


def _get_path(tree, path):
    for p in path:
        tree = getattr(tree, p)
    return tree


def build_cases(group: Group, rows: list[dict], plant, base_params=None, controller=None):
    """The batched :class:`~gimbal_jax.sim.loop.Case` for ``rows`` of ``group``;
    controller: a :class:`~gimbal_jax.sim.controller.ControllerSetup` (gains and
    predictor parameters; default the cascaded PI's defaults)."""
    from ..sim.disturbances import scenario_index
    from ..sim.trajectories import trajectory_index
    from ..solvers import get_solver

    from ..sim.batch import broadcast_cases

    n = len(rows)
    solver = get_solver(group.solver, **group.static)
    params = solver.default_params() if base_params is None else base_params
    batched = broadcast_cases(plant, params,
                              [scenario_index(r["scenario"]) for r in rows],
                              [trajectory_index(r["trajectory"]) for r in rows],
                              [r["seed"] for r in rows],
                              gains=None if controller is None else controller.gains,
                              predictor=None if controller is None else controller.predictor_params)
    keys = [k for k in rows[0] if "." in k] if rows else []
    for k in keys:
        ns, name = k.split(".", 1)
        if ns in ("solver", "sim"):
            continue
        vals = np.array([r[k] for r in rows], np.float64)
        if ns == "params":
            path = name.split(".")
            leaf = np.asarray(_get_path(batched.solver_params, path))
            new = np.broadcast_to(vals.reshape((n,) + (1,) * (leaf.ndim - 1)), leaf.shape)
            batched = batched._replace(solver_params=_set_path(
                batched.solver_params, path, new.astype(leaf.dtype)))
        elif ns == "gains":
            leaf = np.asarray(getattr(batched.gains, name))
            batched = batched._replace(gains=batched.gains._replace(**{name: np.broadcast_to(
                vals.reshape((n,) + (1,) * (leaf.ndim - 1)), leaf.shape).astype(leaf.dtype)}))
        elif ns == "plant":
            leaf = np.asarray(getattr(batched.plant, name))
            batched = batched._replace(plant=dataclasses.replace(batched.plant, **{
                name: np.broadcast_to(vals.reshape((n,) + (1,) * (leaf.ndim - 1)),
                                      leaf.shape).astype(leaf.dtype)}))
        elif ns == "case":
            batched = batched._replace(**{name: vals.astype(np.asarray(getattr(batched, name)).dtype)})
    return batched
