"""``gimbal-jax report DIR``: tables, statistics and figures of a finished sweep."""
from __future__ import annotations

from .common import add_jax_flags, setup_jax


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="write DIR/report.md (+ PNG figures) for a sweep")
    p.add_argument("dir", help="a sweep output folder (gimbal-jax sweep … --out DIR)")
    p.add_argument("--no-latency", action="store_true",
                   help="skip the single-solve latency and convergence measurements")
    add_jax_flags(p)
    p.set_defaults(func=run)


def run(args) -> int:
    setup_jax(args)
    from ..experiments.report import write_report

    path = write_report(args.dir, measure=not args.no_latency)
    print(f"wrote {path}")
    return 0
