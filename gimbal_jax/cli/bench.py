"""``gimbal-jax bench …``: benchmarks written to reports/benchmarks/."""
from __future__ import annotations

import os

from .common import UserError, add_jax_flags, setup_jax


def _default_out() -> str:
    here = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    return os.path.join(here, "reports", "benchmarks")


def add_parser(sub) -> None:
    p = sub.add_parser("bench", help="run a benchmark and write its report")
    bsub = p.add_subparsers(dest="bench", metavar="WHAT")
    ik = bsub.add_parser("ik", help="accuracy and throughput of every IK solver")
    ik.add_argument("--out", default=None, help="folder (default reports/benchmarks)")
    ik.add_argument("--targets", type=int, default=2000, help="targets per geometry")
    ik.add_argument("--scipy-targets", type=int, default=100,
                    help="targets for the (slow) scipy anchor")
    ik.add_argument("--repeats", type=int, default=3)
    add_jax_flags(ik)
    ik.set_defaults(func=run_ik)
    p.set_defaults(func=lambda args: (_ for _ in ()).throw(
        UserError("bench needs a subcommand: ik")) if not getattr(args, "bench", None) else None)


def run_ik(args) -> int:
    setup_jax(args)
    from ..bench.ik import run_bench

    if args.targets < 10 or args.scipy_targets < 1 or args.repeats < 1:
        raise UserError("--targets must be ≥ 10, --scipy-targets and --repeats ≥ 1")
    out = args.out or _default_out()
    print(f"bench ik: {args.targets} targets per geometry → {out}/ik.md")
    run_bench(out, n_targets=args.targets, n_scipy=args.scipy_targets, repeats=args.repeats)
    print(f"wrote {os.path.join(out, 'ik.md')} and ik.json")
    return 0
