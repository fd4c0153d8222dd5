"""``gimbal-jax export``: write a NumPy-only solver artifact (or verify one), or, with
``--target c``, the same solver as C++ for the firmware core (firmware/solver_export.py)."""
from __future__ import annotations

import os

from .common import (UserError, check_out_file, check_out_tree, config_note,
                     default_config_path, print_json)

#: the config sections an exported solver carries (its chain and camera; no plant)
GEOMETRY = ("gimbal",)


def add_parser(sub) -> None:
    p = sub.add_parser("export", help="export a solver for the NumPy runtime",
                       description="Export the hybrid (or fabrik / de) solver with its "
                                   "parameters, the gimbal geometry and self-test vectors "
                                   "into one .npz artifact for gimbal_jax.runtime (no JAX "
                                   "needed to run it).  With --target c, write the hybrid as "
                                   "C++17 for the firmware core (float32, the artifact's "
                                   "chain and parameters in a generated header) into the "
                                   "folder --out.  With --verify, check an artifact.")
    p.add_argument("--config", default=None,
                   help="gimbal config YAML (default: configs/gimbal/two_axis.yaml)")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--params", default=None,
                     help="solver parameter YAML (a 'solver:' section, see "
                          "configs/solver/hybrid.yaml); default: the solver defaults")
    src.add_argument("--from-sweep", default=None, metavar="DIR",
                     help="take the best setting of a finished sweep (DIR/results.csv "
                          "or results.json)")
    src.add_argument("--artifact", default=None, metavar="NPZ",
                     help="--target c: generate from this exported artifact (no JAX) instead "
                          "of exporting one")
    p.add_argument("--target", choices=("numpy", "c"), default="numpy",
                   help="numpy (default): the .npz artifact; c: the C++ solver tree (the "
                        "artifact, gjx_solver_config.hpp, the solver's core sources)")
    p.add_argument("--metric", default=None,
                   help="sweep metric to rank by (default los_error_deg.mean, lower is better)")
    p.add_argument("--maximize", action="store_true", help="higher --metric is better")
    p.add_argument("--out", default=None,
                   help="artifact path (.npz); with --target c a folder")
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
        if args.target != "numpy":
            raise UserError("--verify checks a .npz artifact; it takes no --target c")
        return _verify(args)
    if args.target == "c":
        return _run_c(args)
    if args.artifact:
        raise UserError("--artifact only applies with --target c")
    if not args.out:
        raise UserError("export needs --out PATH (or --verify ARTIFACT)")
    check_out_file("--out", args.out, ".npz")
    summary = _export_npz(args, args.out)
    if args.json:
        print_json(summary)
    else:
        source = summary["source"]
        how = {"params": f"parameters from {args.params}", "defaults": "default parameters",
               "sweep": f"best row of {args.from_sweep} by {source.get('metric')} "
                        f"(rows {source.get('rows')}, value {source.get('value')!r})"}
        print(f"wrote {args.out}: solver {summary['solver']}, {how[source['kind']]}, "
              f"{summary['selftest_vectors']} self-test vectors, sha256 "
              f"{summary['checksum'][:16]}…")
    return 0


def _run_c(args) -> int:
    """--target c: the artifact (exported here into DIR/solver.npz, or --artifact) -> the
    C++ solver tree in DIR."""
    from ..firmware.solver_export import SOLVER_CORE, TREE_FILES, write_solver_tree

    if not args.out:
        raise UserError("export --target c needs --out DIR (a folder for the C++ solver)")
    if args.out.endswith(".npz"):
        raise UserError(f"--out {args.out}: --target c writes a folder (C++ sources and the "
                        f"artifact); give a folder path")
    if args.metric is not None and not args.from_sweep:
        raise UserError("--metric only applies with --from-sweep")
    check_out_tree("--out", args.out, files=TREE_FILES, dirs=("core",))
    check_out_tree("--out", os.path.join(args.out, "core"), files=SOLVER_CORE)
    expected = None
    if args.artifact:
        if not os.path.isfile(args.artifact):
            raise UserError(f"--artifact {args.artifact}: no such file")
        artifact = args.artifact
        if args.config:
            from ..config import load_config
            from ..runtime.kinematics import chain_arrays_from_config
            expected = chain_arrays_from_config(load_config(args.config).gimbal)
    else:
        artifact = os.path.join(args.out, "solver.npz")
        _export_npz(args, artifact, hybrid_only=True)
    summary = write_solver_tree(args.out, artifact, expected_chain=expected)
    if args.json:
        print_json(summary)
    else:
        print(f"wrote {args.out}: C++ hybrid solver ({summary['joints']} joints, population "
              f"{summary['pop_size']}, {summary['selftest_vectors']} self-test vectors) from "
              f"{artifact}; build: see {os.path.join(args.out, 'README.md')}")
    return 0


def _export_npz(args, out: str, hybrid_only: bool = False) -> dict:
    """The artifact at ``out`` from --config and --params / --from-sweep / the defaults (JAX);
    ``hybrid_only``: refuse another solver before anything is compiled (--target c)."""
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
    if hybrid_only and sp.name != "hybrid":
        raise UserError(f"--target c writes the hybrid solver; {args.params or args.from_sweep}"
                        f" selects solver {sp.name!r}")
    config_note(cfg, config_path, GEOMETRY)
    os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)   # --target c's DIR
    summary = export_artifact(cfg.gimbal, sp, out, source,
                              config_file=os.path.abspath(config_path))
    return summary
