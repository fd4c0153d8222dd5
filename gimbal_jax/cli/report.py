"""``gimbal-jax report DIR|LOG``: tables, statistics and figures of a finished sweep, or
the report of a hardware-loop log (a file: see ``gimbal-jax hil-report``)."""
from __future__ import annotations

from .common import UserError, add_jax_flags, check_out_file, setup_jax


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
    p.add_argument("--csv", default=None, metavar="OUT",
                   help="for a hardware-loop log: write its tracking telemetry (the "
                        "samples the report scores, at the device's rate) as a trace file "
                        "in simulate --trace-rate's format, so the two overlay column by "
                        "column: t_s (trajectory time), q_enc_J_rad (the encoder counts "
                        "decoded), q_cmd_J_rad (the reference the protocol defines from "
                        "the applied SET_POINT: q + qd (t - t_sp), at most EXTRAPOLATE_S, "
                        "clamped to the limits; nan where the log cannot tell), "
                        "gyro_J_rad_s (only when every sample has FLAG_GYRO), v_J_V, "
                        "i_J_A, los_error_enc_deg (from the encoder angles); J the joint "
                        "names of the log's config (else joint0, joint1, ...). The "
                        "simulator's other columns (q, qd, tau_dist, los_error, los_az, "
                        "los_el and run, scenario, trajectory, seed) are left out: a log "
                        "does not have them. OUT ending in .npz or .mat writes that format "
                        "(.mat needs scipy). Without --out or --json only this file is "
                        "written")
    p.add_argument("--no-latency", action="store_true",
                   help="skip the single-solve latency and convergence measurements")
    add_jax_flags(p)
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    if os.path.isfile(args.dir):  # a hardware-loop log (JSON lines), not a sweep folder
        from .hil import run_report_cmd
        args.log = args.dir
        if args.csv is not None:
            _write_log_traces(args.dir, args.csv)
            if not (args.out or args.json):
                return 0
        return run_report_cmd(args)
    if args.csv is not None:
        raise UserError(f"--csv {args.csv}: only for a hardware-loop log (a file); "
                        f"{args.dir} is not one (simulate --save DIR --trace-rate writes "
                        f"the simulator's traces)")
    setup_jax(args)
    from ..experiments.report import write_report

    notes = []
    path = write_report(args.dir, measure=not args.no_latency, notes=notes)
    print(f"wrote {path}" + (f" (the folder is incomplete: {len(notes)} "
                             f"note{'s' if len(notes) > 1 else ''} at the top of the report)"
                             if notes else ""))
    return 0


def _write_log_traces(log: str, out: str) -> None:
    """``report LOG --csv OUT``: the log's tracking telemetry as a trace file (no JAX)."""
    from ..hil.report import telemetry_traces
    from . import traces

    fmt = traces.format_of("--csv", out)
    check_out_file("--csv", out)
    if fmt == "mat":
        traces.check_scipy(f"--csv {out}")
    try:
        tab = telemetry_traces(log)
    except (ValueError, KeyError, TypeError, IndexError, OSError) as e:
        msg = str(e) if str(e).startswith(log) else f"{log}: {type(e).__name__}: {e}"
        raise UserError(f"{msg}; --csv {out} not written") from None
    sig = tab["signals"]
    n = sig["q_enc"].shape[1]
    labels = traces.joint_labels(tab["joints"] or [f"joint{k}" for k in range(n)])
    cols = traces.columns(sig, labels)
    # the shortest decimals that give the values back: the logged ones as they were
    # logged, q_cmd (computed from them) exactly
    traces.write(out, fmt, tab["t_s"], cols, digits=None, time_digits=None)
    print(f"wrote {out} ({tab['t_s'].size} samples, {tab['t_s'][0]:g} to "
          f"{tab['t_s'][-1]:g} s: t_s, {', '.join(c for c, _ in cols)})")
