"""``gimbal-jax solve``: IK for a file of targets."""
from __future__ import annotations

import numpy as np

from .. import limits
from .common import UserError, add_jax_flags, atomic_write, check_int, check_out_file, \
    config_note, default_config_path, example_targets_path, print_json, setup_jax, solver_help

#: what ``--out`` may end in (README: "solve --out")
OUT_EXTS = (".npy", ".npz", ".csv")


def add_parser(sub) -> None:
    p = sub.add_parser("solve", help="solve IK for a file of targets",
                       description="Solve inverse kinematics for (N, 3) targets "
                                   "(metres, base frame) and write (N, n_joints) radians.")
    p.add_argument("--config", default=None,
                   help="gimbal config YAML (default: configs/gimbal/two_axis.yaml)")
    p.add_argument("--solver", default="analytic", help=solver_help())
    p.add_argument("--targets", default=None,
                   help=".npy, .npz (key 'targets') or .csv; default: the shipped "
                        "example (2,000 reference targets)")
    p.add_argument("--out", default=None,
                   help="write the joint angles (rad) and each target's status: .csv (a "
                        "column per joint, error_rad, status), .npz (q, error_rad, status, "
                        "status_code) or .npy (q; the statuses beside it in "
                        "NAME.status.npy)")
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


def status_path(out: str) -> str:
    """The statuses beside a ``.npy`` output: ``q.npy`` → ``q.status.npy``."""
    return out[:-len(".npy")] + ".status.npy"


def check_out(out) -> None:
    """``--out`` (and a ``.npy``'s status file beside it) writable, before any work."""
    if out is None:
        return
    if not str(out).endswith(OUT_EXTS):
        check_out_file("--out", out)   # a folder etc. first, as before
        raise UserError(f"--out {out}: expected a file path ending in "
                        f"{', '.join(OUT_EXTS)}")
    check_out_file("--out", out)
    if str(out).endswith(".npy"):
        check_out_file("--out", status_path(str(out)))


def write_solution(out: str, q, error, status, joint_names) -> list[str]:
    """Write the angles and per-target status to ``out``; returns the paths written."""
    from ..status import Status

    names = np.array([Status(int(c)).name.lower() for c in np.asarray(status).reshape(-1)])
    names = names.astype(f"<U{max(len(s.name) for s in Status)}")
    error = np.asarray(error, np.float64).reshape(-1)
    if out.endswith(".csv"):
        import csv
        import io

        buf = io.StringIO()
        w = csv.writer(buf, lineterminator="\n")
        w.writerow([f"q_{n}_rad" for n in joint_names] + ["error_rad", "status"])
        for row, e, st in zip(q, error, names):
            w.writerow([repr(float(x)) for x in row] + [repr(float(e)), st])
        atomic_write(out, lambda fh: fh.write(buf.getvalue()), text=True)
        return [out]
    if out.endswith(".npz"):
        arrays = dict(q=q, error_rad=error, status=names,
                      status_code=np.asarray(status, np.int8).reshape(-1))
        atomic_write(out, lambda fh: np.savez(fh, **arrays))
        return [out]
    side = status_path(out)
    atomic_write(out, lambda fh: np.save(fh, q))
    atomic_write(side, lambda fh: np.save(fh, names))
    return [out, side]


def run(args) -> int:
    check_out(args.out)  # before any work
    check_int("--seed", args.seed, 0, limits.MAX_SEED, "a seed")
    setup_jax(args)
    from ..config import load_config
    from ..io.targets import load_targets
    from ..model import chain_from_config
    from ..solvers import check_supported, get_solver, solve_batch

    config_path = args.config or default_config_path()
    cfg = load_config(config_path)
    config_note(cfg, config_path, uses=("gimbal",))   # IK reads the gimbal section alone
    targets = load_targets(args.targets or example_targets_path())
    chain = chain_from_config(cfg.gimbal)
    solver = get_solver(args.solver)
    if solver.name == "analytic":
        check_supported(chain)
    res = solve_batch(solver, chain, targets, seed=args.seed)
    q = np.asarray(res.q, dtype=np.float64)
    written = []
    if args.out:
        written = write_solution(args.out, q, np.asarray(res.error), np.asarray(res.status),
                                 [j.name for j in cfg.gimbal.joints])
    summary = summarize(np.asarray(res.error), np.asarray(res.status), np.asarray(res.iterations))
    summary["solver"] = solver.name
    if args.json:
        print_json(summary)
    else:
        e = summary["error_deg"]
        st = ", ".join(f"{k} {v}" for k, v in summary["status"].items())
        print(f"{summary['count']} targets, solver {solver.name}: pointing error median "
              f"{e['median']:.3g} deg, p95 {e['p95']:.3g} deg, max {e['max']:.3g} deg; "
              f"status: {st}" + (f"; wrote {', '.join(written)}" if written else ""))
    return 0
