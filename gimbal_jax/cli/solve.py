"""``gimbal-jax solve``: IK for a file of targets."""
from __future__ import annotations

import numpy as np

from .. import limits
from .common import add_jax_flags, atomic_write, check_int, check_out_file, default_config_path, \
    example_targets_path, print_json, setup_jax


def add_parser(sub) -> None:
    p = sub.add_parser("solve", help="solve IK for a file of targets",
                       description="Solve inverse kinematics for (N, 3) targets "
                                   "(metres, base frame) and write (N, n_joints) radians.")
    p.add_argument("--config", default=None,
                   help="gimbal config YAML (default: configs/gimbal/two_axis.yaml)")
    p.add_argument("--solver", default="analytic", help="registered solver name")
    p.add_argument("--targets", default=None,
                   help=".npy, .npz (key 'targets') or .csv; default: the shipped "
                        "example (2,000 reference targets)")
    p.add_argument("--out", default=None, help="write joint angles (rad) to this .npy")
    p.add_argument("--seed", type=int, default=0, help="seed of stochastic solvers")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    add_jax_flags(p)
    p.set_defaults(func=run)


def summarize(errors_rad: np.ndarray, statuses: np.ndarray, iterations=None) -> dict:
    """Summary of a batch: count, pointing error (deg) quantiles, status counts."""
    from ..status import status_names

    deg = np.degrees(np.asarray(errors_rad, dtype=np.float64))
    out = {
        "count": int(deg.size),
        "error_deg": {"median": float(np.median(deg)), "p95": float(np.percentile(deg, 95)),
                      "max": float(np.max(deg))},
        "status": status_names(statuses),
    }
    if iterations is not None:
        out["iterations"] = {"mean": float(np.mean(iterations)),
                             "median": float(np.median(iterations))}
    return out


def run(args) -> int:
    check_out_file("--out", args.out, ".npy")  # before any work
    check_int("--seed", args.seed, 0, limits.MAX_SEED, "a seed")
    setup_jax(args)
    from ..config import load_config
    from ..io.targets import load_targets
    from ..model import chain_from_config
    from ..solvers import check_supported, get_solver, solve_batch

    config_path = args.config or default_config_path()
    cfg = load_config(config_path)
    targets = load_targets(args.targets or example_targets_path())
    chain = chain_from_config(cfg.gimbal)
    solver = get_solver(args.solver)
    if solver.name == "analytic":
        check_supported(chain)
    res = solve_batch(solver, chain, targets, seed=args.seed)
    q = np.asarray(res.q, dtype=np.float64)
    if args.out:
        atomic_write(args.out, lambda fh: np.save(fh, q))
    summary = summarize(np.asarray(res.error), np.asarray(res.status), np.asarray(res.iterations))
    summary["solver"] = solver.name
    if args.json:
        print_json(summary)
    else:
        e = summary["error_deg"]
        st = ", ".join(f"{k} {v}" for k, v in summary["status"].items())
        print(f"{summary['count']} targets, solver {solver.name}: pointing error median "
              f"{e['median']:.3g} deg, p95 {e['p95']:.3g} deg, max {e['max']:.3g} deg; "
              f"status: {st}" + (f"; wrote {args.out}" if args.out else ""))
    return 0
