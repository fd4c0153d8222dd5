"""``gimbal-jax bench loop``: the closed loop's frequency response by sine sweeps through
the nonlinear simulator, each beside the linear model (issue 28 item 6).

For the paper design (configs/gimbal/two_axis.yaml) and the stabilised design
(two_axis_stabilised.yaml):

- the base-motion isolation I(f) of analysis/isolation.py (I1): base pitch and yaw
  sinusoids at 1–200 Hz, the LOS error's RMS excess over a base at rest, in dB; beside
  it the linear loop's sensitivity |1 − T| per joint (analysis/bandwidth.py, B4: the
  linear model has no base-motion input, and the output says so);
- the closed-loop tracking bandwidth (analysis/bandwidth.py, B1/B2): a sine on each
  joint's reference angle, lock-in amplitude and phase of the load angle, the −3 dB
  frequency, beside linearise's model at the same frequencies (B3);
- the stabilised design's loop margins (analysis/margins.py, M1) beside the linear
  model's (tune/design.config_margins).

Written to reports/benchmarks/loop.md, loop.json and loop_bandwidth.png (per joint the
measured points and the linear curve; the isolation beside |1 − T|).
"""
from __future__ import annotations

import os
import time

from .machine import header_markdown, machine_info

HELP = ("isolation, tracking bandwidth and margins of both designs by sine sweeps through "
        "the simulator, beside the linear model")


def add_arguments(p) -> None:
    p.add_argument("--freqs", default=None,
                   help="frequencies, Hz (comma list; default 1,2,5,10,20,50,100,200)")
    p.add_argument("--seeds", type=int, default=2,
                   help="seeds per frequency (isolation and tracking sweeps)")
    p.add_argument("--tracking-freqs", default=None,
                   help="frequencies of the tracking sweep, Hz (comma list, ascending, whole "
                        "numbers of periods in its 1 s window; default "
                        "1,2,3,5,7,10,15,20,30,40,50,70,100,150,200)")
    p.add_argument("--no-tracking", action="store_true",
                   help="leave the tracking-bandwidth sweep out")


def measure(freqs=None, seeds: int = 2) -> dict:
    """{design label: measure_isolation} for the two shipped designs."""
    from ..base import shipped_path
    from ..config import load_config
    from ..analysis.isolation import AMPLITUDES, FREQUENCIES_HZ, measure_isolation

    freqs = tuple(FREQUENCIES_HZ if freqs is None else freqs)
    out = {}
    for label, name in (("paper design", "two_axis"), ("stabilised design",
                                                        "two_axis_stabilised")):
        t0 = time.perf_counter()
        th, w = AMPLITUDES[label]
        out[label] = measure_isolation(load_config(shipped_path("configs", "gimbal",
                                                                f"{name}.yaml")), freqs,
                                       seeds=tuple(range(seeds)), angle_deg=th, rate_deg_s=w)
        out[label]["wall_s"] = time.perf_counter() - t0
    return out


def _tracking_freqs(text):
    """The --tracking-freqs list (Hz), checked: one UserError line when it is not usable."""
    from ..analysis import bandwidth as bw
    from ..base import UserError

    if text is None:
        return list(bw.FREQUENCIES_HZ)
    try:
        freqs = [float(f) for f in text.split(",") if f.strip()]
    except ValueError:
        raise UserError(f"--tracking-freqs {text!r}: expected a comma list of Hz") from None
    window = bw.DURATION_S - bw.SETTLE_S
    if not freqs or min(freqs) <= 0 or max(freqs) > 1000:
        raise UserError(f"--tracking-freqs {text!r}: expected frequencies in (0, 1000] Hz")
    if any(b <= a for a, b in zip(freqs, freqs[1:])):
        raise UserError(f"--tracking-freqs {text!r}: expected ascending frequencies")
    odd = [f for f in freqs if abs(f * window - round(f * window)) > 1e-6]
    if odd:
        raise UserError(f"--tracking-freqs {text!r}: {odd[0]:g} Hz is not a whole number of "
                        f"periods in the {window:g} s lock-in window")
    return freqs


def run(args, out_dir: str) -> int:
    from ..base import UserError
    from ..analysis import bandwidth as bw
    from ..experiments.store import atomic_write_json

    freqs = None
    if args.freqs:
        try:
            freqs = [float(f) for f in args.freqs.split(",") if f.strip()]
        except ValueError:
            raise UserError(f"--freqs {args.freqs!r}: expected a comma list of Hz") from None
        if not freqs or min(freqs) <= 0 or max(freqs) > 1000:
            raise UserError(f"--freqs {args.freqs!r}: expected frequencies in (0, 1000] Hz")
    if not 1 <= args.seeds <= 64:
        raise UserError(f"--seeds {args.seeds}: expected 1 to 64")
    tfreqs = None if args.no_tracking else _tracking_freqs(args.tracking_freqs)
    print(f"bench loop: isolation sine sweeps, {args.seeds} seeds"
          + ("" if tfreqs is None else f", tracking sweeps at {len(tfreqs)} frequencies")
          + f" → {out_dir}/loop.md")
    res = measure(freqs, args.seeds)
    from ..analysis.margins import measure_margins
    from ..base import shipped_path
    from ..config import load_config
    from ..tune.design import config_margins
    stab_cfg = load_config(shipped_path("configs", "gimbal", "two_axis_stabilised.yaml"))
    t0 = time.perf_counter()
    margins = measure_margins(stab_cfg)
    margins_wall = time.perf_counter() - t0
    margins_lin = config_margins(stab_cfg)
    beside = bw.isolation_beside_designs(res)
    tracking = (None if tfreqs is None
                else bw.measure_designs(tfreqs, seeds=tuple(range(args.seeds))))
    rep = {"machine": machine_info(), "designs": res, "margins": margins,
           "margins_linear": margins_lin, "margins_wall_s": margins_wall,
           "isolation_linear": beside, "tracking": tracking, "seeds": args.seeds}
    os.makedirs(out_dir, exist_ok=True)
    atomic_write_json(os.path.join(out_dir, "loop.json"), rep)
    png = write_report(rep, out_dir)
    print(f"wrote {os.path.join(out_dir, 'loop.md')}, loop.json"
          + (f" and {png}" if png else ""))
    return 0


def write_report(rep: dict, out_dir: str):
    """loop.md (and loop_bandwidth.png with a tracking sweep) from the measured ``rep``
    (loop.json's document); returns the figure's name or None."""
    from ..analysis import bandwidth as bw
    from ..analysis.isolation import AMPLITUDES, DURATION_S, SETTLE_S, isolation_table
    from ..analysis.margins import PROBE_V

    res, margins, margins_lin = rep["designs"], rep["margins"], rep["margins_linear"]
    beside, tracking = rep["isolation_linear"], rep["tracking"]
    seeds = rep.get("seeds", len(next(iter(res.values()))["seeds"]))
    margins_wall = rep["margins_wall_s"]
    md = ["# Frequency response by sine sweeps (gimbal-jax bench loop)", "",
          header_markdown(rep["machine"]), "", "## Base-motion isolation",
          "", "Base pitch and yaw sinusoids of amplitude min(θ_max, ω_max/2πf) each ("
          + "; ".join(f"{k}: θ_max {a:g}°, ω_max {b:g}°/s" for k, (a, b) in AMPLITUDES.items())
          + "), an "
          f"inertially fixed target (the step trajectory after its step), {DURATION_S:g} s "
          f"runs, the LOS error's RMS after {SETTLE_S:g} s; isolation = the RMS excess over "
          "the same seed with the base at rest, over the base angle's RMS "
          "(analysis/isolation.py, I1), mean over "
          f"{seeds} seeds, dB.  ≤: the excess is below 5 % of the rest run's RMS (the "
          "run's resolution); the bound is given.  Hybrid IK at 50 Hz, the ideal tracker, "
          "each design's own config (the stabilised design with its base IMU).", ""]
    md += isolation_table(res)
    md += ["", "| design | LOS error at rest (RMS, deg) | wall (s) |", "|---|---:|---:|"]
    for lab, r in res.items():
        rms0 = sum(r["rms0_deg"]) / len(r["rms0_deg"])
        md.append(f"| {lab} | {rms0:.3g} | {r['wall_s']:.0f} |")
    md += ["", "## Loop margins of the stabilised design (sine sweep) beside the linear model",
           "", f"The loop broken at each joint's motor voltage by a {PROBE_V:g} V sine, "
           "L = −V_c/V_a from "
           "lock-in sums (analysis/margins.py, M1), 10–1500 Hz, through the nonlinear "
           "simulator (every unmodelled term on); linear: the same rule on the linear loop "
           "broken at the same point (tune/design.config_margins: tune/linear.open_loop, "
           f"nominal plant, q = 0).  Sweep wall {margins_wall:.0f} s.", "",
           "| joint | | gain crossover (Hz) | phase margin (°) | phase crossover (Hz) | "
           "gain margin (dB) | delay margin (ms) |", "|---|---|---:|---:|---:|---:|---:|"]
    for joint, m in margins.items():
        for kind, r in (("measured", m), ("linear", margins_lin.get(joint))):
            if r is None:
                continue
            md.append(f"| {joint} | {kind} | {r['gain_crossover_hz']:.0f} | "
                      f"{r['phase_margin_deg']:.1f} | {r['phase_crossover_hz']:.0f} | "
                      f"{r['gain_margin_db']:.1f} | {1e3 * r['delay_margin_s']:.2f} |")
    md.append("")
    png = None
    if tracking is not None:
        png = bw.bandwidth_figure(tracking, os.path.join(out_dir, "loop_bandwidth.png"), res,
                                  beside)
        md += bw.bandwidth_section(tracking, png, res, beside, heading="##")
        md += ["| design | tracking sweep wall (s) |", "|---|---:|"]
        md += [f"| {lab} | {r['wall_s']:.0f} |" for lab, r in tracking.items()]
        md.append("")
    else:
        md += ["## Base-motion isolation beside the linear model", "",
               "The linear model has no base-motion input; the linear loop's sensitivity "
               "|1 − T| per joint beside the measured isolation (analysis/bandwidth.py, B4; "
               "a reference curve, not a bound).", ""]
        md += bw.isolation_linear_table(res, beside) + ["",
                                                        "Tracking sweep left out (--no-tracking).",
                                                        ""]
    with open(os.path.join(out_dir, "loop.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(md))
    return png
