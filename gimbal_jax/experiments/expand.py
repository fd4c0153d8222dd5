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
from .spec import CASE_KEYS, CONFIG_AXES, CONFIG_ROOTS, SIM_KEYS, SweepSpec


@dataclasses.dataclass
class Group:
    index: int
    solver: str
    static: dict            # solver factory keywords
    sim: dict               # SimSpec keywords
    rows: list[dict]        # one per case: scenario, trajectory, seed, <param>: value
    #: plant fields of the rows' config-key values: {((key, value), …): {field: array}}
    #: (the base config with those keys set, through components/plant_arrays.py)
    plant_values: dict = dataclasses.field(default_factory=dict)

    @property
    def label(self) -> str:
        parts = [self.solver] + [f"{k}={v}" for k, v in sorted(self.static.items())]
        parts += [f"sim.{k}={v}" for k, v in sorted(self.sim.items())
                  if k in ("prediction", "ik_every", "delay_steps")
                  or k == "control_delay_steps" and v]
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


def is_config_key(param: str) -> bool:
    """Is this axis written as a config key (rather than in a sweep namespace)?  A
    ``plant.X`` with one dot naming a PlantModel field is the old internal name."""
    if param in CONFIG_AXES:
        return True
    ns, _, rest = param.partition(".")
    if ns not in CONFIG_ROOTS:
        return False
    return not (ns == "plant" and "." not in rest and rest in _plant_fields())


def _plant_fields() -> set:
    from ..model.plant import PlantModel

    return {f.name for f in dataclasses.fields(PlantModel)} - {
        "chain", "bodies", "substeps", "rigid_every", "sensors"}  # structure: base config


def _set_key(data: dict, key: str, value) -> dict:
    """A copy of the config mapping ``data`` with the dotted ``key`` set to ``value``."""
    import copy

    out = copy.deepcopy(data) if data is not None else {}
    cur = out
    parts = key.split(".")
    for p in parts[:-1]:
        nxt = cur.get(p)
        if not isinstance(nxt, dict):
            nxt = cur[p] = {}
        cur = nxt
    cur[parts[-1]] = value
    return out


def _config_with(base_data: dict, items) -> Any:
    """The base config with each (key, value) of ``items`` set, through the config schema
    (its range checks, did-you-mean on keys and on choice values); raises ConfigError."""
    from ..config.root import Config
    from ..config.schema import parse

    data = base_data
    for k, v in items:
        data = _set_key(data, k, v)
    return parse(Config, data)


def check_config_axes(sp: SweepSpec, base_data: dict) -> None:
    """Axes written as config keys: the key must be in :data:`~.spec.CONFIG_AXES` (an
    unknown key gets the schema's did-you-mean), and every value must pass the config
    schema with the base config around it (``axes[i].values[j]: <key>: <why>``).  (The
    plausibility rules over the values: config/plausibility.check_sweep_axes, run by
    ``gimbal-jax sweep``.)"""
    import difflib

    setters: dict = {}
    for i, ax in enumerate(sp.axes):    # two axes must not set one internal field
        for f in _internal(ax.param):
            if f in setters and sp.axes[setters[f]].param != ax.param:
                raise ConfigError(f"axes[{i}].param",
                                  f"{ax.param!r} sets {f}, as axes[{setters[f]}] "
                                  f"({sp.axes[setters[f]].param!r}) does: keep one of them")
            setters.setdefault(f, i)
    for i, ax in enumerate(sp.axes):
        if not is_config_key(ax.param):
            continue
        if ax.param not in CONFIG_AXES:
            pts = ax.points()
            try:     # the schema names an unknown key, with its did-you-mean
                _config_with(base_data, [(ax.param, pts[0] if pts else 0)])
            except ConfigError as e:
                if "unknown key" in e.detail:
                    raise ConfigError(f"axes[{i}].param", f"{e.path}: {e.detail}") from None
            hint = difflib.get_close_matches(ax.param, list(CONFIG_AXES), n=1)
            extra = f" (did you mean {hint[0]!r}?)" if hint else ""
            raise ConfigError(f"axes[{i}].param",
                              f"{ax.param!r} is a config key a sweep does not vary{extra}; "
                              f"the sweepable keys are listed in README.md (Sweep specs)")
        for j, v in enumerate(ax.points()):
            if isinstance(v, tuple):
                raise ConfigError(f"axes[{i}].values[{j}]",
                                  f"expected a single value for {ax.param} (one per case, set "
                                  f"on every joint alike), found {list(v)!r}")
            try:
                _config_with(base_data, [(ax.param, v)])
            except ConfigError as e:
                raise ConfigError(f"axes[{i}].values[{j}]",
                                  f"{ax.param} = {v!r}: {e.path + ': ' if e.path and e.path != ax.param else ''}"
                                  f"{e.detail}") from None


def _internal(param: str) -> tuple:
    """The internal fields an axis sets (``plant.backlash_width``, ``gains.kp_pos`` …)."""
    t = CONFIG_AXES.get(param)
    if t is None:
        return (param,) if param.split(".", 1)[0] in ("plant", "gains", "sim") else ()
    ns = {"plant": "plant", "gains": "gains", "predictor": "predictor", "sim": "sim"}[t.kind]
    return tuple(f"{ns}.{f}" for f in t.fields)


def check_axes(sp: SweepSpec, n_joints: int, controller_kind: str = "cascaded_pi") -> None:
    """Every axis must name a real parameter of at least one listed solver (axes written
    as config keys: :func:`check_config_axes`)."""
    from ..model.plant import PlantModel
    from ..sim.controller import gain_fields
    from ..solvers import get_solver

    plant_fields = {f.name for f in dataclasses.fields(PlantModel)} - {
        "chain", "bodies", "substeps", "rigid_every", "sensors"}  # structure: base config
    for i, ax in enumerate(sp.axes):
        where = f"axes[{i}].param"
        if is_config_key(ax.param):
            if ax.solvers is not None:
                for j, s in enumerate(ax.solvers):
                    if s not in sp.solvers:
                        raise ConfigError(f"axes[{i}].solvers[{j}]", f"{s!r} is not one of the "
                                                                     f"sweep's solvers "
                                                                     f"{list(sp.solvers)}")
            continue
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


def expand(sp: SweepSpec, control_rate_hz: float, n_joints: int, controller=None, *,
           config=None, base_data=None) -> list[Group]:
    """All groups of the sweep, in their deterministic order.  controller: the base
    config's ``controller:`` section (kind, predictor, computation delay); config /
    base_data: the base config (loaded, and as the file's mapping: axes written as
    config keys are set into it and validated by the config schema)."""
    from ..config.controller import Controller
    from ..sim.loop import sim_controller_keywords

    controller = controller or (config.controller if config is not None else Controller())
    check_axes(sp, n_joints, controller.kind)
    keyed = [ax for ax in sp.axes if is_config_key(ax.param)]
    if keyed:
        if base_data is None:
            if config is None:
                raise ConfigError(f"axes[{sp.axes.index(keyed[0])}].param",
                                  f"{keyed[0].param!r} is a config key: the sweep needs its "
                                  f"base config to set it")
            from ..config.schema import to_dict
            base_data = to_dict(config)
        check_config_axes(sp, base_data)
    plant_cache: dict = {}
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
                target = CONFIG_AXES.get(k)
                if k == "sim.ik_rate_hz":
                    sim["ik_every"] = _ik_every(float(v), control_rate_hz)
                elif k.startswith("sim."):
                    sim[k[4:]] = v
                elif target is not None and target.kind == "sim":
                    if target.fields[0] == "control_delay_steps":   # s → periods
                        sim.update({"control_delay_steps": sim_controller_keywords(
                            dataclasses.replace(controller, computation_delay_s=float(v)),
                            1.0 / control_rate_hz)["control_delay_steps"]})
                    else:
                        sim[target.fields[0]] = v
            key = (tuple(sorted(static.items())), tuple(sorted(sim.items())))
            grp = by_static.get(key)
            if grp is None:
                grp = by_static[key] = Group(len(groups) + len(by_static), solver, static, sim, [])
            cont = {k: v for k, v in combo.items()}
            pkey = plant_key(combo)
            if pkey and pkey not in grp.plant_values:
                if pkey not in plant_cache:
                    plant_cache[pkey] = _plant_values(base_data, pkey, sp)
                grp.plant_values[pkey] = plant_cache[pkey]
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


def plant_key(row: dict) -> tuple:
    """((config key, value), …) of a row's axes written as plant config keys, in order."""
    return tuple((k, v) for k, v in row.items()
                 if k in CONFIG_AXES and CONFIG_AXES[k].kind == "plant")


def _plant_values(base_data: dict, pkey: tuple, sp: SweepSpec) -> dict:
    """{PlantModel field: array} of the base config with the keys of ``pkey`` set."""
    from ..components.plant_arrays import plant_arrays_from_config

    try:
        cfg = _config_with(base_data, pkey)
    except ConfigError as e:   # each value passed alone: a combination contradicts
        what = ", ".join(f"{k} = {v!r}" for k, v in pkey)
        raise ConfigError("axes", f"the combination {what}: {e.path}: {e.detail}") from None
    arrays = plant_arrays_from_config(cfg)
    fields = dict.fromkeys(f for k, _ in pkey for f in CONFIG_AXES[k].fields)
    return {f: np.asarray(arrays[f], np.float64) for f in fields}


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
        target = CONFIG_AXES.get(k)
        if target is not None:    # an axis written as a config key (spec.CONFIG_AXES)
            if target.kind in ("gains", "predictor"):
                vals = np.array([r[k] for r in rows], np.float64)
                tree = batched.gains if target.kind == "gains" else batched.predictor
                name = target.fields[0]
                leaf = np.asarray(getattr(tree, name))
                tree = tree._replace(**{name: np.broadcast_to(
                    vals.reshape((n,) + (1,) * (leaf.ndim - 1)), leaf.shape).astype(leaf.dtype)})
                batched = batched._replace(**{target.kind: tree})
            continue   # sim: static (the group's SimSpec); plant: below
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
    if rows and plant_key(rows[0]):
        # plant fields of config keys: the base config with the row's keys set
        per_row = [group.plant_values[plant_key(r)] for r in rows]
        for f in per_row[0]:
            leaf = np.asarray(getattr(batched.plant, f))
            vals = np.stack([pv[f] for pv in per_row]).reshape(leaf.shape)
            batched = batched._replace(plant=dataclasses.replace(
                batched.plant, **{f: vals.astype(leaf.dtype)}))
    return batched
