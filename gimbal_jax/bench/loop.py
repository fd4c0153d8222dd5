"""``gimbal-jax bench loop``: the closed loop's base-motion isolation by sine sweeps.

For the paper design (configs/gimbal/two_axis.yaml) and the stabilised design
(two_axis_stabilised.yaml), the isolation I(f) of analysis/isolation.py (I1): base
pitch and yaw sinusoids of 0.05° at 1–200 Hz through the nonlinear simulator, the LOS
error's RMS excess over a base at rest, in dB.  Written to reports/benchmarks/loop.md
and loop.json, with the stabilised design's loop margins by sine sweep
(analysis/margins.py).  Still missing (issue 28 item 6): the tracking bandwidth and the
linear model beside each.
"""
from __future__ import annotations

import os
import time

from .machine import header_markdown, machine_info

HELP = "base-motion isolation of both designs by sine sweeps through the simulator"


def add_arguments(p) -> None:
    p.add_argument("--freqs", default=None,
                   help="frequencies, Hz (comma list; default 1,2,5,10,20,50,100,200)")
    p.add_argument("--seeds", type=int, default=2, help="seeds per frequency")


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


def run(args, out_dir: str) -> int:
    from ..base import UserError
    from ..analysis.isolation import AMPLITUDES, DURATION_S, SETTLE_S, isolation_table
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
    print(f"bench loop: isolation sine sweeps, {args.seeds} seeds → {out_dir}/loop.md")
    res = measure(freqs, args.seeds)
    from ..analysis.margins import measure_margins
    from ..base import shipped_path
    from ..config import load_config
    margins = measure_margins(load_config(shipped_path("configs", "gimbal",
                                                       "two_axis_stabilised.yaml")))
    rep = {"machine": machine_info(), "designs": res, "margins": margins}
    os.makedirs(out_dir, exist_ok=True)
    atomic_write_json(os.path.join(out_dir, "loop.json"), rep)
    md = ["# Base-motion isolation (gimbal-jax bench loop)", "", header_markdown(rep["machine"]),
          "", "Base pitch and yaw sinusoids of amplitude min(θ_max, ω_max/2πf) each ("
          + "; ".join(f"{k}: θ_max {a:g}°, ω_max {b:g}°/s" for k, (a, b) in AMPLITUDES.items())
          + "), an "
          f"inertially fixed target (the step trajectory after its step), {DURATION_S:g} s "
          f"runs, the LOS error's RMS after {SETTLE_S:g} s; isolation = the RMS excess over "
          "the same seed with the base at rest, over the base angle's RMS "
          "(analysis/isolation.py, I1), mean over "
          f"{args.seeds} seeds, dB.  ≤: the excess is below 5 % of the rest run's RMS (the "
          "run's resolution); the bound is given.  Hybrid IK at 50 Hz, the ideal tracker, "
          "each design's own config (the stabilised design with its base IMU).", ""]
    md += isolation_table(res)
    md += ["", "| design | LOS error at rest (RMS, deg) | wall (s) |", "|---|---:|---:|"]
    for lab, r in res.items():
        rms0 = sum(r["rms0_deg"]) / len(r["rms0_deg"])
        md.append(f"| {lab} | {rms0:.3g} | {r['wall_s']:.0f} |")
    md += ["", "## Loop margins of the stabilised design (sine sweep)", "",
           "The loop broken at each joint's motor voltage by a 0.3 V sine, L = −V_c/V_a from "
           "lock-in sums (analysis/margins.py, M1), 10–1500 Hz, through the nonlinear "
           "simulator (every unmodelled term on).", "",
           "| joint | gain crossover (Hz) | phase margin (°) | phase crossover (Hz) | "
           "gain margin (dB) | delay margin (ms) |", "|---|---:|---:|---:|---:|---:|"]
    for joint, m in margins.items():
        md.append(f"| {joint} | {m['gain_crossover_hz']:.0f} | {m['phase_margin_deg']:.1f} | "
                  f"{m['phase_crossover_hz']:.0f} | {m['gain_margin_db']:.1f} | "
                  f"{1e3 * m['delay_margin_s']:.2f} |")
    md += ["", "Not yet measured here: the closed-loop tracking bandwidth and the linear "
           "model's prediction beside each curve (issue 28 item 6).", ""]
    with open(os.path.join(out_dir, "loop.md"), "w", encoding="utf-8") as fh:
        fh.write("\n".join(md))
    print(f"wrote {os.path.join(out_dir, 'loop.md')} and loop.json")
    return 0
