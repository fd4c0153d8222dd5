"""``gimbal-jax bench sim``: closed-loop throughput versus batch size.

Runs/s and simulated steps/s of the batch runner for batch sizes 1 … 10,000
with analytic IK and with hybrid IK at 50 Hz (compile time apart), and the
NumPy twin (``twin.closed_loop``: same controller, trajectories,
disturbances and plant equations, a plain Python loop over the cases) as the
baseline, measured in the same run.  Throughput is measured on short runs
(``--duration``, default 0.2 s = 200 control steps); the time for 10,000 runs
of the full 8 s protocol is extrapolated from the measured steps/s and checked
against one measured full-length batch.
"""
from __future__ import annotations

import math
import os
import time

import numpy as np

from .machine import header_markdown, machine_info

HELP = "closed-loop throughput vs batch size, against the NumPy twin"


def add_arguments(p) -> None:
    p.add_argument("--sizes", default="1,10,100,1000,10000", help="batch sizes (comma list)")
    p.add_argument("--duration", type=float, default=0.2, help="s simulated per run")
    p.add_argument("--solvers", default="analytic,hybrid")
    p.add_argument("--chunk", type=int, default=None,
                   help="cases per compiled call (default: 1008 on CPU, from device memory "
                        "on GPU)")
    p.add_argument("--numpy-runs", type=int, default=3, help="runs of the NumPy baseline")
    p.add_argument("--full-check", type=int, default=10000,
                   help="batch size of the measured full 8 s protocol runs with the "
                        "default plant (0: skip)")
    p.add_argument("--full-solvers", default="analytic,hybrid",
                   help="IK solvers of the measured full 8 s runs")
    p.add_argument("--exact-check", type=int, default=128,
                   help="batch size of the full 8 s check of the exact plant, also the "
                        "cases of the fidelity comparison (0: skip)")
    p.add_argument("--convergence", default="10,40,160",
                   help="plant sub-step counts of the discretisation-convergence check "
                        "(2.4 s runs, S1/S2/S3, circular, default and harsh plant; the "
                        "contract compares the config's count with 16x it; empty: skip)")
    p.add_argument("--isp-batch", type=int, default=64,
                   help="batch size of the ISP throughput rows: the stabilised design as it "
                        "was (fixed base, no base IMU, no unmodelled terms) and on a "
                        "multirotor base with every unmodelled term, the base IMU and the "
                        "camera tracker, in the same run (0: skip)")
    p.add_argument("--plants", default="default,exact",
                   help="plant variants: default (the config's: rigid-body terms "
                        "linearised once per control period) and/or exact (evaluated at "
                        "every sub-step)")


def _cases(plant, solver, n):
    from ..sim import make_cases
    from ..solvers import get_solver

    scen = ("S1", "S2", "S3")
    per = -(-n // len(scen))
    c = make_cases(plant, get_solver(solver).default_params(), scenarios=scen,
                   trajectories=("circular",), seeds=range(per))
    import jax
    return jax.tree.map(lambda x: x[:n], c)


def run(args, out_dir: str) -> int:
    from ..base import UserError, default_config_path
    from ..config import load_config
    from ..model.plant import plant_model_from_config, plant_model_to_numpy
    from ..twin import closed_loop as npl
    from ..sim import SimSpec, default_gains, run_batch

    try:
        sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    except ValueError:
        raise UserError(f"--sizes {args.sizes!r}: expected a comma list of integers") from None
    if not sizes or min(sizes) < 1 or args.duration <= 0 or (args.chunk is not None
                                                              and args.chunk < 1):
        raise UserError("--sizes must be positive integers, --duration and --chunk positive")
    cfg = load_config(default_config_path())
    plant = plant_model_from_config(cfg)
    import dataclasses

    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    variants = {"default": plant, "exact": dataclasses.replace(plant, rigid_every=1)}
    names = [v.strip() for v in args.plants.split(",") if v.strip()]
    if not names or any(v not in variants for v in names):
        raise UserError(f"--plants {args.plants!r}: expected default and/or exact")
    import jax

    full_solvers = [s.strip() for s in args.full_solvers.split(",") if s.strip()]
    from ..sim.chunking import on_cpu
    if args.chunk is None and on_cpu(jax.devices()):
        args.chunk = 1008   # the CPU rule (sim/batch.py); elsewhere run_batch sizes chunks
    rep = {"machine": machine_info(), "duration_s": args.duration, "chunk": args.chunk,
           "devices": len(jax.devices()),
           "substeps": plant.substeps, "rigid_every": plant.rigid_every, "rows": []}
    steps = round(args.duration / 1e-3)
    for solver, vname, n in [(s, v, n) for v in names for s in solvers for n in sizes]:
        pl = variants[vname]
        spec = SimSpec(solver=solver, duration_s=args.duration)
        cases = _cases(pl, solver, n)
        t0 = time.perf_counter()
        run_batch(spec, cases, chunk_size=args.chunk)
        first = time.perf_counter() - t0
        t0 = time.perf_counter()
        run_batch(spec, cases, chunk_size=args.chunk)
        el = time.perf_counter() - t0
        from ..sim.batch import _nudge
        chunk = _nudge(min(args.chunk, n)) if args.chunk else "from device memory"
        row = {"solver": solver, "plant": vname, "batch": n, "run_s": el,
               "compile_s": max(first - el, 0.0),
               "steps_per_s": n * steps / el, "runs_per_s_8s": n * steps / el / 8000.0}
        rep["rows"].append(row)
        print(f"  {solver} ({vname} plant) batch {n}: {row['steps_per_s']:.3g} steps/s "
              f"(compile {row['compile_s']:.1f} s, chunk {chunk})")
    # NumPy twin baseline (analytic IK), same scenarios, one case at a time
    p_np = plant_model_to_numpy(plant)
    g = {k: np.asarray(v, np.float64) for k, v in default_gains(plant.n_joints)._asdict().items()}
    t0 = time.perf_counter()
    for k in range(args.numpy_runs):
        npl.simulate(p_np, g, scenario=1 + k % 3, trajectory=1, seed=k, n_steps=steps)
    el = time.perf_counter() - t0
    rep["numpy"] = {"runs": args.numpy_runs, "steps": steps, "run_s": el,
                    "steps_per_s": args.numpy_runs * steps / el}
    print(f"  NumPy twin: {rep['numpy']['steps_per_s']:.3g} steps/s")
    spec8 = lambda solver: SimSpec(solver=solver, duration_s=8.0)
    rep["full_check"] = []
    errs = {}
    checks = [(sv, "default", args.full_check) for sv in full_solvers if args.full_check] + \
        ([("analytic", "exact", args.exact_check)] if args.exact_check and "exact" in names else [])
    for solver, vname, n in checks:
        cases = _cases(variants[vname], solver, n)
        t0 = time.perf_counter()
        res = run_batch(spec8(solver), cases, chunk_size=args.chunk)
        el = time.perf_counter() - t0     # includes compiling (once, seconds)
        errs[(solver, vname)] = np.asarray(res.los_error_deg, np.float64)
        rep["full_check"].append({"solver": solver, "plant": vname, "batch": n, "run_s": el,
                                  "steps_per_s": n * 8000 / el,
                                  "los_error_deg_mean": float(errs[(solver, vname)].mean())})
        print(f"  full 8 s protocol, {solver}, {vname} plant, batch {n}: {el:.1f} s")
    if ("analytic", "default") in errs and ("analytic", "exact") in errs:
        k = min(len(errs[("analytic", "default")]), len(errs[("analytic", "exact")]))
        d = np.abs(errs[("analytic", "exact")][:k] - errs[("analytic", "default")][:k])
        rep["fidelity"] = {"cases": k, "mean_abs_diff_deg": float(d.mean()),
                           "max_abs_diff_deg": float(d.max())}
    conv = [int(x) for x in args.convergence.split(",") if x.strip()]
    if conv:
        from ..sim.convergence import convergence_rows
        base = plant.substeps
        counts = sorted(set(conv) | {base, 16 * base})
        rep["convergence"] = convergence_rows(plant, counts, chunk=args.chunk)
        from ..sim.convergence import stabilised_convergence_rows
        from ..config import load_config as _load
        from ..base import shipped_path as _shipped
        sbase = _load(_shipped("configs", "gimbal", "two_axis_stabilised.yaml")).plant.substeps
        rep["stabilised_substeps"] = sbase
        rep["convergence"] += stabilised_convergence_rows(
            sorted({sbase, 4 * sbase, 16 * sbase}), chunk=args.chunk)
        for r in rep["convergence"]:
            print(f"  convergence: {r['variant']} plant, {r['substeps']} sub-steps, mean LOS "
                  f"error {r['los_error_deg']:.5f} deg, electrical {r['electrical_energy_J']:.5f} J")
    if args.isp_batch:
        rep["isp"] = isp_rows(args.isp_batch, args.duration, args.chunk)
        for r in rep["isp"]:
            print(f"  ISP: {r['variant']}, batch {r['batch']}: {r['steps_per_s']:.3g} steps/s")
    rep["stability"] = stability_rows(cfg)
    os.makedirs(out_dir, exist_ok=True)
    from ..experiments.store import atomic_write_json
    atomic_write_json(os.path.join(out_dir, "sim.json"), rep)
    md = render(rep)
    tmp = os.path.join(out_dir, "sim.md.tmp")
    with open(tmp, "w") as fh:
        fh.write(md)
    os.replace(tmp, os.path.join(out_dir, "sim.md"))
    print(f"wrote {os.path.join(out_dir, 'sim.md')}")
    return 0


#: the stabilised design as it was before issue 28: what ``isp_rows`` switches off
_PLAIN = {("hardware", "base_imu", "present"): False,
          ("plant", "structural_mode", "present"): False,
          ("hardware", "gyro", "delay_s"): 0.0, ("hardware", "gyro", "misalignment_deg"): 0.0,
          ("hardware", "gyro", "scale_factor_error"): 0.0,
          ("hardware", "gyro", "g_sensitivity_deg_s_per_g"): 0.0,
          ("hardware", "encoder", "eccentricity_arcsec"): 0.0,
          ("plant", "cable", "stiffness_Nm_per_rad"): 0.0,
          ("plant", "cable", "hysteresis_Nm"): 0.0, ("hardware", "motor", "cogging_Nm"): 0.0}
_FULL = {("plant", "base_motion", "kind"): "multirotor",
         ("hardware", "tracker", "kind"): "camera"}


def isp_rows(batch: int, duration: float, chunk) -> list[dict]:
    """Steps/s of the stabilised design as it was (fixed base, no base IMU, no unmodelled
    terms) and with the whole ISP model on (multirotor base, base IMU, camera tracker,
    every unmodelled term), hybrid IK at 50 Hz, S1/S2/S3, in this run."""
    from ..base import shipped_path
    from ..config import load_config
    from ..config.loader import config_variant
    from ..model.plant import plant_model_from_config
    from ..sim import SimSpec, make_cases, run_batch
    from ..sim.controller import controller_from_config
    from ..sim.loop import sim_controller_keywords
    from ..solvers import get_solver

    base = load_config(shipped_path("configs", "gimbal", "two_axis_stabilised.yaml"))
    runs = []
    for variant, changes in (("stabilised, as before issue 28", _PLAIN),
                             ("stabilised, moving base + every ISP term", _FULL)):
        cfg = config_variant(base, changes)
        dt = 1.0 / cfg.hardware.control_rate_hz
        plant = plant_model_from_config(cfg)
        ctl = controller_from_config(cfg, plant, dt)
        spec = SimSpec(solver="hybrid", duration_s=max(duration, 0.2), dt=dt, ik_every=80,
                       **sim_controller_keywords(cfg.controller, dt))
        per = -(-batch // 3)
        cases = make_cases(plant, get_solver("hybrid").default_params(),
                           scenarios=("S1", "S2", "S3"), seeds=range(per), gains=ctl.gains,
                           predictor=ctl.predictor_params)
        run_batch(spec, cases, chunk_size=chunk)     # compile
        runs.append((variant, spec, cases, 3 * per))
    best = [math.inf] * len(runs)
    for _ in range(3):   # interleaved, best of three: the two share the machine's load
        for i, (_, spec, cases, _) in enumerate(runs):
            t0 = time.perf_counter()
            run_batch(spec, cases, chunk_size=chunk)
            best[i] = min(best[i], time.perf_counter() - t0)
    rows = [{"variant": v, "batch": n, "run_s": el, "steps_per_s": n * spec.n_steps / el}
            for (v, spec, _, n), el in zip(runs, best)]
    rows[1]["ratio"] = rows[1]["steps_per_s"] / rows[0]["steps_per_s"]
    return rows


def stability_rows(cfg) -> list[dict]:
    """The linear discrete check of the cascaded loop (analysis/stability.py) in both drive
    modes, at q = 0, for the config's plant and for the harsh (light-rotor) variant."""
    from ..analysis.stability import load_inertia_at, loop_modes
    from ..twin.plant import params_from_config
    from ..sim.convergence import HARSH

    p = params_from_config(cfg)
    gains = {k: np.asarray(v, np.float64) for k, v in _default_gains(p).items()}
    out = []
    for variant, pv in (("default", p), ("harsh", dict(
            p, rotor_inertia=np.full_like(p["rotor_inertia"], HARSH["rotor_inertia"]),
            backlash_stiffness=p["backlash_stiffness"] * HARSH["stiffness_factor"]))):
        inertia = load_inertia_at(pv, np.zeros(len(pv["gear_ratio"])))
        for r in loop_modes(pv, gains, 1e-3, inertia):
            out.append({"variant": variant, "joint": int(r["joint"]), "mode": r["mode"],
                        "spectral_radius": float(r["spectral_radius"]),
                        "oscillatory_radius": _num(r.get("oscillatory_radius")),
                        "stable": bool(r["stable"]),
                        "phase_margin_deg": _num(r.get("full_phase_margin_deg")),
                        "gain_margin_db": _num(r.get("full_gain_margin_db"))})
    return out


def _num(x):
    return None if x is None else float(x)


def _default_gains(p):
    from ..sim import default_gains
    return default_gains(len(p["gear_ratio"]))._asdict()


def render(rep: dict) -> str:
    np_rate = rep["numpy"]["steps_per_s"]
    lines = ["# Closed-loop simulation benchmark (`gimbal-jax bench sim`)", "",
             header_markdown(rep["machine"]),
             f"- protocol: 1 kHz control, IK every 20 steps (50 Hz), disturbances S1/S2/S3, "
             f"circular trajectory; plant {rep['substeps']} sub-steps per period, rigid-body "
             f"terms every {rep['rigid_every']} sub-step(s) (default plant); "
             f"{rep.get('devices', 1)} JAX device(s), the batch sharded across them",
             f"- throughput measured on {rep['duration_s']:g} s runs "
             f"({round(rep['duration_s'] * 1000)} steps), best of one steady run after the "
             f"compiling one; "
             + (f"chunks of {rep['chunk']} cases" if rep.get("chunk") else
                "chunks sized from device memory"),
             f"- baseline: the NumPy twin (`twin.closed_loop`, analytic IK) in a Python loop, "
             f"{rep['numpy']['runs']} runs: **{np_rate:,.0f} steps/s**", "",
             "| solver | plant | batch | steps/s | runs/s (8 s protocol) | compile s | ratio to "
             "NumPy twin | 10,000 × 8 s runs (extrapolated) |",
             "|---|---|---|---|---|---|---|---|"]
    for r in rep["rows"]:
        t10k = 10000 * 8000 / r["steps_per_s"]
        lines.append(f"| {r['solver']} | {r['plant']} | {r['batch']:,} | {r['steps_per_s']:,.0f} | "
                     f"{r['runs_per_s_8s']:.2f} | {r['compile_s']:.1f} | "
                     f"{r['steps_per_s'] / np_rate:,.0f}× | {t10k / 60:.1f} min |")
    for fc in rep.get("full_check") or []:
        lines += ["", f"**Measured full protocol** ({fc['plant']} plant, {fc['solver']} IK at "
                      f"50 Hz): {fc['batch']:,} runs × 8 s took {fc['run_s']:.1f} s = "
                      f"{fc['run_s'] / 60:.2f} min including compilation "
                      f"({fc['steps_per_s']:,.0f} steps/s, "
                      f"{fc['steps_per_s'] / np_rate:,.0f}× the NumPy twin); mean LOS error "
                      f"{fc['los_error_deg_mean']:.4g} deg."]
    if rep.get("fidelity"):
        f = rep["fidelity"]
        lines += ["", f"Fidelity of the default plant (rigid-body terms and their q-derivatives "
                      f"once per 1 ms period, continued to first order) against the exact one "
                      f"(re-evaluated every sub-step) on the first {f['cases']} of those runs: "
                      f"mean |Δ LOS error| {f['mean_abs_diff_deg']:.3g} deg, max "
                      f"{f['max_abs_diff_deg']:.3g} deg (with the motor encoder the load's "
                      "place in the free play is unobserved, so small force differences "
                      "move it).  The free lossless plant keeps its energy within 1e-3 of "
                      "the exchanged energy over 8 s with either (tests/test_plant.py)."]
    if rep.get("isp"):
        lines += ["", "## ISP model throughput (issue 28)", "",
                  "The stabilised design (4 kHz, hybrid IK at 50 Hz, S1/S2/S3, "
                  f"{rep['duration_s']:g} s runs, measured in this run, the two interleaved, "
                  "best of three each): as it was (fixed base, "
                  "no base IMU, none of the unmodelled terms) and on a multirotor base with "
                  "the base IMU, the camera tracker and every unmodelled term on.  The fixed "
                  "base is compiled as known to be still (`model/plant.base_rate`): its "
                  "rigid-body terms leave out the base-rate columns and its sensors the base "
                  "rate, work a moving base cannot skip, so the ratio holds that saving too "
                  "besides the cost of the ISP terms.", "",
                  "| variant | batch | steps/s | ratio |", "|---|---|---|---|"]
        for r in rep["isp"]:
            lines.append(f"| {r['variant']} | {r['batch']} | {r['steps_per_s']:,.0f} | "
                         f"{r.get('ratio', 1.0):.2f} |")
    if rep.get("convergence"):
        from ..sim.convergence import CONTRACT_REL, HARSH, contract
        lines += ["", "## Discretisation convergence (plant sub-steps per control period)", "",
                  "Same 6 cases (S1/S2/S3 × 2 seeds, circular target, analytic IK, 2.4 s: S3's "
                  "step at 2.0 s included), only "
                  "the sub-step count changed.  *harsh*: rotor inertia "
                  f"{HARSH['rotor_inertia']:.1e} kg·m² and contact stiffness "
                  f"×{HARSH['stiffness_factor']:g} (a light rotor on a stiff mesh).  "
                  "*stabilised*: two_axis_stabilised.yaml (4 kHz control period of 250 µs, "
                  "its controller and gains, direct drive with its 400 Hz structural mode and "
                  "every unmodelled term on); *stabilised, multirotor*: the same on the "
                  "multirotor base profile.  p99: of each run's per-step error after 0.5 s, mean "
                  "over the cases.  The "
                  "contract (docs/credibility.md#sub-step-convergence): "
                  f"within {100 * CONTRACT_REL:g} % of 16× finer "
                  "sub-steps.", "",
                  "| plant | sub-steps | h (µs) | mean LOS error (deg) | max LOS error (deg) | "
                  "p99 (deg) | electrical energy (J) |", "|---|---|---|---|---|---|---|"]
        for c in rep["convergence"]:
            lines.append(f"| {c['variant']} | {c['substeps']} | {c['h_us']:.3g} | "
                         f"{c['los_error_deg']:.5f} | {c['los_error_max_deg']:.5f} | "
                         f"{c.get('los_error_p99_deg', float('nan')):.5f} | "
                         f"{c['electrical_energy_J']:.5f} |")
        lines += ["", "| plant | sub-steps vs 16× | Δ mean | Δ max | Δ p99 | Δ energy | within "
                      f"{100 * CONTRACT_REL:g} % |", "|---|---|---|---|---|---|---|"]
        for v, k, d, ok in contract(rep["convergence"], rep["substeps"],
                                    {"stabilised": rep.get("stabilised_substeps"),
                                     "stabilised, multirotor": rep.get("stabilised_substeps")}):
            lines.append(f"| {v} | {k} vs {16 * k} | {100 * d['los_error_deg']:.3f} % | "
                         f"{100 * d['los_error_max_deg']:.3f} % | "
                         f"{100 * d.get('los_error_p99_deg', float('nan')):.3f} % | "
                         f"{100 * d['electrical_energy_J']:.3f} % | {'yes' if ok else '**no**'} |")
    if rep.get("stability"):
        f = lambda v, fmt: "–" if v is None else format(v, fmt)
        lines += ["", "## Stability of the cascaded loop in both drive modes", "",
                  "Linear discrete closed loop (analysis/stability.py: the controller's "
                  "difference equations, the plant discretised exactly under a zero-order "
                  "hold, 1 ms) at q = 0 with the default gains: *coupled* — rotor and load "
                  "joined by the contact spring; *gap* — the rotor alone in the free play.  "
                  "ρ: spectral radius (the slow real pole of the position PI sits near 0.999; "
                  "ρ_osc: the largest oscillatory mode); margins of the whole cascade broken "
                  "at the voltage.", "",
                  "| plant | joint | mode | ρ | ρ_osc | stable | PM (deg) | GM (dB) |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in rep["stability"]:
            lines.append(f"| {r['variant']} | {r['joint']} | {r['mode']} | "
                         f"{r['spectral_radius']:.4f} | {f(r['oscillatory_radius'], '.3f')} | "
                         f"{'yes' if r['stable'] else '**no**'} | "
                         f"{f(r['phase_margin_deg'], '.1f')} | {f(r['gain_margin_db'], '.1f')} |")
        lines += ["", "The harsh variant's gap mode is unstable with these gains (the rotor "
                      "hunts in the free play); its figures still converge because the contact "
                      "is integrated implicitly, but they describe a rattling drive."]
    lines += ["", "The 10,000-run column of the table divides 80 M control steps by the "
                  "measured steps/s of that row (an extrapolation); the full-protocol lines "
                  "above are measured end to end.", ""]
    return "\n".join(lines)
