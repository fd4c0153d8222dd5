"""Pick the best parameter setting of a finished sweep (``export --from-sweep DIR``).

Contract (the sweep result store, experiments/store.py, writes it): DIR holds
``results.csv`` (header row) or ``results.json``
(a list of row objects, or ``{"rows": [...]}``; nested objects are flattened
with dots).  Columns named ``param.<path>`` (or ``params.<path>``) are solver
parameters, ``<path>`` a dotted key of the ``solver:`` section
(``param.de.F``, ``param.hybrid.polish_steps``, ``param.name``); every other
column is a metric or bookkeeping (``scenario``, ``seed``…).  Rows with equal
parameters (one per scenario × seed) are grouped and the metric averaged; the
best group is the lowest mean of ``--metric`` (default ``los_error_deg.mean``;
``--maximize`` for higher-is-better); rows whose metric is missing or not
finite are skipped.  Standard library only.
"""
from __future__ import annotations

import csv
import json
import math
import os

from ..config.schema import ConfigError

__all__ = ["DEFAULT_METRIC", "pick_best"]

DEFAULT_METRIC = "los_error_deg.mean"
_PREFIXES = ("param.", "params.")


def _flatten(obj, prefix=""):
    out = {}
    for k, v in obj.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _scalar(text):
    """A CSV cell as int, float, bool or str."""
    if not isinstance(text, str):
        return text
    s = text.strip()
    if s.lower() in ("true", "false"):
        return s.lower() == "true"
    for conv in (int, float):
        try:
            return conv(s)
        except ValueError:
            pass
    return s


def _read_rows(folder: str):
    csv_path = os.path.join(folder, "results.csv")
    json_path = os.path.join(folder, "results.json")
    if not os.path.isdir(folder):
        raise ConfigError("", "sweep folder not found", file=folder)
    if os.path.exists(csv_path):
        try:
            with open(csv_path, newline="", encoding="utf-8") as fh:
                rows = [{k: _scalar(v) for k, v in r.items() if k is not None}
                        for r in csv.DictReader(fh)]
        except (OSError, UnicodeDecodeError, csv.Error) as e:
            raise ConfigError("", f"cannot read sweep results ({e})", file=csv_path) from None
        return csv_path, rows
    if os.path.exists(json_path):
        try:
            with open(json_path, encoding="utf-8") as fh:
                data = json.load(fh)
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise ConfigError("", f"cannot read sweep results ({e})", file=json_path) from None
        if isinstance(data, dict):
            data = data.get("rows")
        if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
            raise ConfigError("", "expected a list of row objects (or {\"rows\": [...]})",
                              file=json_path)
        return json_path, [_flatten(r) for r in data]
    raise ConfigError("", "no results.csv or results.json in the sweep folder "
                          "(has the sweep finished?)", file=folder)


def _nest(flat: dict) -> dict:
    out: dict = {}
    for path, v in flat.items():
        node = out
        keys = path.split(".")
        for k in keys[:-1]:
            node = node.setdefault(k, {})
            if not isinstance(node, dict):
                raise ConfigError(path, "parameter column clashes with another column")
        node[keys[-1]] = v
    return out


#: sweep-store columns (gimbal_jax.experiments) → ``solver:`` section paths, per solver.
_STATIC = {"pop_size": "de.pop_size", "generations": "de.generations",
           "strategy": "de.strategy", "bound_rule": "de.bound_rule",
           "polish_steps": "hybrid.polish_steps", "n_spread": "hybrid.n_spread",
           "max_iterations": "fabrik.max_iterations", "fabrik_iterations": "fabrik.max_iterations"}
_DYNAMIC = {
    "de": {"F": "de.F", "CR": "de.CR", "tol": "de.tol"},
    "fabrik": {"tol": "fabrik.tol", "joint_gain": "fabrik.joint_gain"},
    "hybrid": {"de.F": "de.F", "de.CR": "de.CR", "de.tol": "de.tol", "fabrik.tol": "fabrik.tol",
               "fabrik.joint_gain": "fabrik.joint_gain"},
}
_WEIGHT_PREFIX = {"de": "weights.", "hybrid": "de.weights.", "fabrik": None}


def _store_rows(rows):
    """Rows of the project's sweep store (``gimbal-jax sweep``: columns ``solver``,
    ``solver.X``, ``params.X``, per-run metrics) in this module's contract: solver
    columns become ``param.<solver-section path>``, other namespaces are dropped
    from the selection (they are not solver parameters), ``X.mean`` aliases the
    per-run metric X (its group mean is what is compared)."""
    import math as _m

    out = []
    for r in rows:
        name = r.get("solver")
        new = {k: v for k, v in r.items() if not k.startswith(("solver.", "params.", "gains.",
                                                               "plant.", "case.", "sim."))}
        new["param.name"] = name
        for k, v in r.items():
            if v is None or v == "":
                continue
            if k.startswith("solver.") and k[7:] in _STATIC:
                new["param." + _STATIC[k[7:]]] = v
            elif k.startswith("params."):
                path = k[7:]
                wp = _WEIGHT_PREFIX.get(name)
                if path == "spread" and name == "hybrid":
                    new["param.hybrid.spread_deg"] = _m.degrees(float(v))
                elif path in _DYNAMIC.get(name, {}):
                    new["param." + _DYNAMIC[name][path]] = v
                elif wp and path.startswith(wp):
                    new["param.weights." + path[len(wp):]] = v
                else:
                    raise ConfigError(k, f"sweep parameter {k!r} of solver {name!r} has no "
                                         f"place in the exported solver's parameters")
        for k, v in list(new.items()):
            if not k.startswith("param.") and isinstance(v, (int, float)):
                new.setdefault(f"{k}.mean", v)
        out.append(new)
    return out


def pick_best(folder: str, metric: str = DEFAULT_METRIC, maximize: bool = False):
    """(solver-section mapping, record) of the best setting of the sweep in ``folder``.

    record: file, metric, direction, value (the group mean), rows (0-based row
    indices of the group, in file order), n_rows, n_groups, params (flat).
    """
    folder = os.fspath(folder)
    path, rows = _read_rows(folder)
    if os.path.exists(os.path.join(folder, "manifest.json")) and rows and "solver" in rows[0]:
        rows = [r for r in _store_rows(rows) if r["param.name"] in _DYNAMIC]
        if not rows:
            raise ConfigError("", "the sweep has no exportable solver (fabrik, de, hybrid)",
                              file=path)
    if not rows:
        raise ConfigError("", "the sweep results have no rows", file=path)
    columns = set().union(*rows)
    pcols = sorted(c for c in columns if c.startswith(_PREFIXES))
    if metric not in columns:
        raise ConfigError("", f"no metric column {metric!r}; columns: "
                              f"{', '.join(sorted(columns - set(pcols)))}", file=path)
    groups: dict[tuple, list[int]] = {}
    for i, r in enumerate(rows):
        v = r.get(metric)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            continue
        key = tuple((c, r.get(c)) for c in pcols)
        groups.setdefault(key, []).append(i)
    if not groups:
        raise ConfigError("", f"no row has a finite value of {metric!r}", file=path)
    sign = -1.0 if maximize else 1.0
    score = {k: sum(rows[i][metric] for i in idx) / len(idx) for k, idx in groups.items()}
    best = min(groups, key=lambda k: (sign * score[k], groups[k][0]))
    flat = {c.split(".", 1)[1]: v for c, v in best if v is not None and v != ""}
    record = {"kind": "sweep", "folder": os.path.abspath(folder), "file": os.path.basename(path),
              "metric": metric, "direction": "max" if maximize else "min",
              "value": score[best], "rows": groups[best], "n_rows": len(rows),
              "n_groups": len(groups), "params": flat}
    return _nest(flat), record
