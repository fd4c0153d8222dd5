"""``gimbal-jax report DIR|LOG``: tables, statistics and figures of a finished sweep, or
the report of a hardware-loop log (a file: see ``gimbal-jax hil-report``)."""
from __future__ import annotations

from .common import add_jax_flags, setup_jax


def add_parser(sub) -> None:
    p = sub.add_parser("report", help="write DIR/report.md (+ PNG figures) for a sweep, or "
                                      "the report of a hardware-loop log file")
    p.add_argument("dir", help="a sweep output folder (gimbal-jax sweep … --out DIR), or a "
                               "log written by gimbal-jax hil --log")
    p.add_argument("--out", default=None,
                   help="for a hardware-loop log: write the markdown here (default: stdout)")
    p.add_argument("--no-sim", action="store_true",
                   help="for a hardware-loop log: skip the simulator comparison")
    p.add_argument("--json", action="store_true",
                   help="for a hardware-loop log: print the figures as JSON")
    p.add_argument("--no-latency", action="store_true",
                   help="skip the single-solve latency and convergence measurements")
    add_jax_flags(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    if os.path.isfile(args.dir):  # a hardware-loop log (JSON lines), not a sweep folder
        from .hil import run_report_cmd
        args.log = args.dir
        return run_report_cmd(args)
    setup_jax(args)
    from ..experiments.report import write_report

    notes = []
    path = write_report(args.dir, measure=not args.no_latency, notes=notes)
    print(f"wrote {path}" + (f" (the folder is incomplete: {len(notes)} "
                             f"note{'s' if len(notes) > 1 else ''} at the top of the report)"
                             if notes else ""))
    return 0
