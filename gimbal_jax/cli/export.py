"""``gimbal-jax export``: write a NumPy-only solver artifact (or verify one)."""
from __future__ import annotations

import os

from .common import UserError, check_out_file, config_note, default_config_path, print_json

#: the config sections an exported solver carries (its chain and camera; no plant)
GEOMETRY = ("gimbal",)


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a solver for the NumPy runtime",
                       description="Export the hybrid (or fabrik / de) solver with its "
                                   "parameters, the gimbal geometry and self-test vectors "
                                   "into one .npz artifact for gimbal_jax.runtime (no JAX "
                                   "needed to run it).  With --verify, check an artifact.")
    p.add_argument("--config", default=None,
                   help="gimbal config YAML (default: configs/gimbal/two_axis.yaml)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--params", default=None,
                     help="solver parameter YAML (a 'solver:' section, see "
                          "configs/solver/hybrid.yaml); default: the solver defaults")
    src.add_argument("--from-sweep", default=None, metavar="DIR",
                     help="take the best setting of a finished sweep (DIR/results.csv "
                          "or results.json)")
    p.add_argument("--metric", default=None,
                   help="sweep metric to rank by (default los_error_deg.mean, lower is better)")
    p.add_argument("--maximize", action="store_true", help="higher --metric is better")
    p.add_argument("--out", default=None, help="artifact path (.npz)")
    p.add_argument("--verify", default=None, metavar="ARTIFACT",
                   help="load ARTIFACT with the NumPy runtime (checksum, self-test, "
                        "geometry against --config) instead of exporting")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--no-cache", action="store_true",
                   help="do not use the persistent JAX compilation cache")
    p.set_defaults(func=run)


def _verify(args) -> int:
    from ..config import load_config
    from ..runtime import load_solver
    from ..runtime.kinematics import chain_arrays_from_config

    cfg = load_config(args.config) if args.config else None
    expected = chain_arrays_from_config(cfg.gimbal) if cfg is not None else None
    s = load_solver(args.verify, expected_chain=expected)
    if cfg is not None:
        config_note(cfg, args.config, GEOMETRY)
    summary = {"artifact": args.verify, "solver": s.name, "ok": True,
               "source": s.metadata.get("source"),
               "geometry_checked": expected is not None}
    if args.json:
        print_json(summary)
    else:
        print(f"{args.verify}: OK ({s.name}; checksum and self-test passed"
              + ("; geometry matches the config" if expected is not None else "") + ")")
    return 0


def run(args) -> int:
    if args.verify:
        return _verify(args)
    if not args.out:
        raise UserError("export needs --out PATH (or --verify ARTIFACT)")
    check_out_file("--out", args.out, ".npz")
    if args.metric is not None and not args.from_sweep:
        raise UserError("--metric only applies with --from-sweep")
    args.x64 = True  # the artifact and its self-test vectors are float64
    from .common import setup_jax
    setup_jax(args)

    from ..config import ConfigError, load_config, load_solver_params, parse
    from ..config.solver import SolverParams
    from ..deploy.export import export_artifact

    config_path = args.config or default_config_path()
    cfg = load_config(config_path)
    if args.params:
        sp = load_solver_params(args.params)
        source = {"kind": "params", "file": os.path.abspath(args.params)}
    elif args.from_sweep:
        from ..deploy.sweep import DEFAULT_METRIC, pick_best

        section, source = pick_best(args.from_sweep, args.metric or DEFAULT_METRIC,
                                    maximize=args.maximize)
        try:
            sp = parse(SolverParams, section, "solver")
        except ConfigError as e:
            raise e.with_file(os.path.join(source["folder"], source["file"])
                              + f" (best row {source['rows'][0]})") from None
    else:
        sp = SolverParams()
        source = {"kind": "defaults"}
    try:
        sp.check_joints(cfg.gimbal.n_joints)
    except ConfigError as e:
        raise e.with_file(args.params or args.from_sweep or "defaults") from None
    config_note(cfg, config_path, GEOMETRY)
    summary = export_artifact(cfg.gimbal, sp, args.out, source,
                              config_file=os.path.abspath(config_path))
    if args.json:
        print_json(summary)
    else:
        how = {"params": f"parameters from {args.params}", "defaults": "default parameters",
               "sweep": f"best row of {args.from_sweep} by {source.get('metric')} "
                        f"(rows {source.get('rows')}, value {source.get('value')!r})"}
        print(f"wrote {args.out}: solver {summary['solver']}, {how[source['kind']]}, "
              f"{summary['selftest_vectors']} self-test vectors, sha256 "
              f"{summary['checksum'][:16]}…")
    return 0
