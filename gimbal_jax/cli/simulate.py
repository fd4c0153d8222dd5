"""``gimbal-jax simulate``: closed-loop runs of one solver × scenario × trajectory × seeds."""
from __future__ import annotations

import json
import os
import sys

import numpy as np

from ..names import PREDICTOR_CHOICES
from .common import UserError, add_jax_flags, atomic_write, canonical_names, check_chunk, \
    check_duration, check_ik_rate, check_out_tree, check_seeds, check_steps, check_workload, \
    config_note, default_config_path, print_json, run_health, setup_jax, \
    solver_help
from . import traces


#: sim.summary.CURRENT_DEFINITION (not imported: it loads JAX; tests/test_sweep_axes.py
#: checks the two agree)
CURRENT_HELP = (
    "current_peak_A and current_rms_A are on one time base, the plant's sub-steps "
    "(0.1 ms at 1 kHz and 10 sub-steps; i: a sub-step's mean armature current): "
    "current_rms_A = max over joints of sqrt(mean of i^2 over the run); current_peak_A "
    "= max over joints and control periods of sqrt(mean of i^2 over the period), the "
    "largest 1-period RMS current, so peak >= RMS")


def add_parser(sub) -> None:
    p = sub.add_parser("simulate", help="closed-loop simulation (paper protocol)",
                       description="Run the 1 kHz closed loop with IK at 50 Hz for a number "
                                   "of seeds and print mean ± SD of each metric over seeds.",
                       epilog=CURRENT_HELP)
    p.add_argument("--config", default=None, help="config YAML (default two_axis.yaml)")
    p.add_argument("--solver", default="hybrid", help=solver_help())
    p.add_argument("--scenario", default="S1",
                   help="none, S1, S2, S3 or base (comma list ok, any case)")
    p.add_argument("--trajectory", default="circular",
                   help="sinusoidal, circular, step, moving20, moving45, near_limits (comma "
                        "list ok, any case)")
    p.add_argument("--seeds", type=int, default=10, help="number of seeds (0..N-1)")
    p.add_argument("--duration", type=float, default=8.0, help="s (paper: 8)")
    p.add_argument("--ik-rate", type=float, default=50.0, help="Hz (paper: 50)")
    p.add_argument("--prediction", default=None,
                   choices=PREDICTOR_CHOICES,
                   help="setpoint predictor between IK updates (default: the config's "
                        "controller.predictor)")
    p.add_argument("--delay", type=int, default=0, choices=(0, 1),
                   help="one-step computation delay of the IK result")
    p.add_argument("--chunk", type=int, default=None,
                   help="cases per compiled batch (default: 504 on CPU, as many as fit in "
                        "device memory on GPU)")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.add_argument("--save", default=None, metavar="DIR",
                   help="folder to keep per-run metrics and traces: DIR/runs.npz (every "
                        "metric per run, the traces trace_deg and los_azel_deg, scenario, "
                        "trajectory, seed) and DIR/summary.json (arguments and summary)")
    p.add_argument("--trace-rate", type=float, default=None, metavar="HZ", help=traces.HELP)
    p.add_argument("--trace-format", default=None, metavar="LIST", help=traces.FORMAT_HELP)
    add_jax_flags(p)
    p.set_defaults(func=run)


def _names(text, allowed, what):
    return canonical_names(text, allowed, f"--{what}")


def run(args) -> int:
    # sizes and the output folder first: nothing is loaded, allocated or compiled before
    check_seeds("--seeds", args.seeds)
    check_duration("--duration", args.duration)
    check_chunk("--chunk", args.chunk)
    if args.trace_rate is not None and not args.save:
        raise UserError(f"--trace-rate {args.trace_rate:g}: needs --save DIR (the traces are "
                        f"written to DIR/{traces.TRACE_FILE})")
    formats = ()
    if args.trace_format is not None:
        if args.trace_rate is None:
            raise UserError(f"--trace-format {args.trace_format}: needs --save DIR and "
                            f"--trace-rate HZ")
        formats = traces.parse_formats("--trace-format", args.trace_format)
        if "mat" in formats:
            traces.check_scipy("--trace-format mat")
    elif args.trace_rate is not None:
        formats = ("csv",)
    check_out_tree("--save", args.save, ("runs.npz", "summary.json")
                   + tuple(f"traces.{f}" for f in formats))
    setup_jax(args)
    from ..config import load_config
    from ..model.plant import plant_model_from_config
    from ..sim import SCENARIOS, TRAJECTORIES, SimSpec, make_cases, run_batch
    from ..sim.summary import SCALAR_METRICS, UNITS, summarize_runs
    from ..solvers import get_solver

    scenarios = _names(args.scenario, SCENARIOS, "scenario")
    trajectories = _names(args.trajectory, TRAJECTORIES, "trajectory")
    check_workload(args.seeds * len(scenarios) * len(trajectories), args.duration,
                   f"--seeds {args.seeds} × {len(scenarios)} scenarios × "
                   f"{len(trajectories)} trajectories")
    config_path = args.config or default_config_path()
    cfg = load_config(config_path)
    solver = get_solver(args.solver)
    control_hz = cfg.hardware.control_rate_hz
    ik_every = check_ik_rate("--ik-rate", args.ik_rate, control_hz)
    n_steps = check_steps(args.duration, control_hz, ik_every)
    trace_kw = {}
    if args.trace_rate is not None:
        trace_kw["trace_every"] = traces.trace_every("--trace-rate", args.trace_rate,
                                                     control_hz, ik_every, n_steps)
        traces.check_rows("--trace-rate", args.seeds * len(scenarios) * len(trajectories),
                          n_steps // trace_kw["trace_every"])
    from ..sim.controller import controller_from_config
    from ..sim.loop import sim_controller_keywords
    ctl_kw = sim_controller_keywords(cfg.controller, 1.0 / control_hz)
    if args.prediction is not None:
        ctl_kw["prediction"] = args.prediction
    if cfg.controller.kind == "stabilised" and not cfg.hardware.gyro.present:
        raise UserError(f"{args.config}: controller.kind stabilised reads a payload rate "
                        f"gyro: set hardware.gyro.present: true")
    if trace_kw:
        trace_kw["trace_signals"] = True
    try:
        spec = SimSpec(solver=solver.name, duration_s=args.duration, dt=1.0 / control_hz,
                       ik_every=ik_every, delay_steps=args.delay, **ctl_kw, **trace_kw)
    except ValueError as e:
        raise UserError(f"--duration {args.duration} / --ik-rate {args.ik_rate}: {e}") from None
    if solver.name == "analytic":
        from ..model import chain_from_config
        from ..solvers import check_supported
        check_supported(chain_from_config(cfg.gimbal))
    from ..config.sections import check_sound_defaults
    check_sound_defaults(cfg, config_path)
    plant = plant_model_from_config(cfg)
    ctl = controller_from_config(cfg, plant, 1.0 / control_hz)
    cases = make_cases(plant, solver.default_params(), scenarios=scenarios,
                       trajectories=trajectories, seeds=range(args.seeds), gains=ctl.gains,
                       predictor=ctl.predictor_params)
    config_note(cfg, config_path)
    metrics = run_batch(spec, cases, chunk_size=args.chunk)
    signals = None
    if spec.trace_signals:
        metrics, signals = metrics
    groups = {}
    k = 0
    for sc in scenarios:
        for tr in trajectories:
            groups[(sc, tr)] = slice(k, k + args.seeds)
            k += args.seeds
    summary = {f"{sc}/{tr}": summarize_runs(metrics, idx) for (sc, tr), idx in groups.items()}
    if args.save:
        _save(args.save, metrics, scenarios, trajectories, args.seeds, summary, vars(args),
              trace_every=spec.trace_every if trace_kw else None, control_hz=control_hz,
              signals=signals, formats=formats,
              joints=traces.joint_labels(j.name for j in cfg.gimbal.joints))
    health = run_health(metrics, steps_per_run=round(args.duration * control_hz),
                        duration_s=args.duration,
                        scenarios=[sc for sc in scenarios for _ in trajectories
                                   for _ in range(args.seeds)],
                        rated_current_A=cfg.hardware.motor.rated_current_A)
    if args.json:
        print_json(summary if len(summary) > 1 else next(iter(summary.values())))
        print(health, file=sys.stderr)   # stdout stays one JSON document
        return 0
    for key, s in summary.items():
        print(f"{solver.name} · {key} · {args.seeds} seeds (mean ± SD over seeds)")
        for m in SCALAR_METRICS:
            mean, sd = s[f"{m}.mean"], s[f"{m}.sd"]
            print(f"  {m:22s} {mean:12.5g} ± {sd:<10.3g} {UNITS[m]}")
    print(health)
    return 0


def _save(folder, metrics, scenarios, trajectories, seeds, summary, argv, *,
          trace_every=None, control_hz=None, signals=None, formats=(), joints=()) -> None:
    """runs.npz and summary.json; with ``trace_every`` (--trace-rate) also the traces'
    sample times in runs.npz (``trace_t_s``) and DIR/traces.<format> of the LOS traces
    and the joint ``signals`` (sim.loop.TraceSignals; cli/traces.py)."""
    try:
        os.makedirs(folder, exist_ok=True)
    except OSError as e:
        raise UserError(f"--save {folder}: cannot create it ({e.strerror or e})") from None
    arrays = {k: np.asarray(v) for k, v in metrics._asdict().items()}
    sc = [s for s in scenarios for _ in trajectories for _ in range(seeds)]
    tr = [t for _ in scenarios for t in trajectories for _ in range(seeds)]
    arrays["scenario"] = np.asarray(sc)
    arrays["trajectory"] = np.asarray(tr)
    arrays["seed"] = np.tile(np.arange(seeds), len(scenarios) * len(trajectories))
    if trace_every is not None:
        t_s = traces.sample_times(arrays["trace_deg"].shape[-1], trace_every, control_hz)
        arrays["trace_t_s"] = t_s
        sig = {k: (None if v is None else np.asarray(v))
               for k, v in signals._asdict().items()}
        sig.update(los_error=arrays["trace_deg"], los_az=arrays["los_azel_deg"][..., 0],
                   los_el=arrays["los_azel_deg"][..., 1])
        # float32 needs 9 significant digits to come back exactly, float64 (--x64) 17
        digits = 17 if arrays["trace_deg"].dtype.itemsize > 4 else 9
        cols = traces.columns(sig, joints)
        for fmt in formats:
            traces.write(os.path.join(folder, f"traces.{fmt}"), fmt, t_s, cols,
                         (sc, tr, arrays["seed"]), digits=digits)
    atomic_write(os.path.join(folder, "runs.npz"),
                 lambda fh: np.savez_compressed(fh, **arrays))
    doc = {"args": {k: v for k, v in argv.items() if k != "func"}, "summary": summary}
    atomic_write(os.path.join(folder, "summary.json"),
                 lambda fh: json.dump(doc, fh, indent=2), text=True)
