"""``gimbal-jax tune SPEC --out DIR``: gains of the stabilised controller by gradients
(optax) through the linearised closed loop, validated in the full simulator."""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os

from .common import (UserError, add_jax_flags, atomic_write, check_out_tree, config_note,
                     print_json, setup_jax)

OUT_FILES = ("tuned.yaml", "report.md", "loss.png", "history.json", "validation.json",
             "checkpoint.npz")


def add_parser(sub) -> None:
    p = sub.add_parser("tune", help="tune the stabilised controller's gains (optax)",
                       description="Minimise the design loss of the linearised discrete "
                                   "closed loop over log-gains with optax, then validate the "
                                   "tuned, hand-set and random-search gains on fresh seeds "
                                   "in the full simulator.  Writes DIR/tuned.yaml (a config "
                                   "simulate/sweep/export accept), DIR/report.md, "
                                   "DIR/loss.png; resumes from DIR/checkpoint.npz.")
    p.add_argument("spec", help="tune spec YAML (e.g. sweeps/tune_stabilised.yaml)")
    p.add_argument("--out", required=True, help="output folder")
    p.add_argument("--restart", action="store_true",
                   help="discard DIR/checkpoint.npz and start from the config's gains")
    p.add_argument("--no-validate", action="store_true",
                   help="stop after the optimisation (writes tuned.yaml and history.json)")
    p.add_argument("--json", action="store_true", help="print a JSON summary")
    add_jax_flags(p)
    p.set_defaults(func=run)


def _fingerprint(*paths) -> str:
    h = hashlib.sha256()
    for p in paths:
        with open(p, "rb") as fh:
            h.update(fh.read())
    return h.hexdigest()[:16]


def run(args, stop_after=None) -> int:
    check_out_tree("--out", args.out, OUT_FILES)
    from ..tune.spec import load_tune_spec
    spec, base = load_tune_spec(args.spec)
    from ..config import load_config
    from ..config.sections import check_sound_defaults
    cfg = load_config(base)
    if cfg.controller.kind != "stabilised":
        raise UserError(f"{args.spec}: base_config {os.path.basename(base)} has controller.kind "
                        f"{cfg.controller.kind!r}; gimbal-jax tune tunes the stabilised "
                        f"controller (set controller.kind: stabilised)")
    if not cfg.hardware.gyro.present:
        raise UserError(f"{base}: the stabilised controller needs hardware.gyro.present: true")
    check_sound_defaults(cfg, base)
    setup_jax(args)
    import numpy as np

    from ..model.plant import plant_model_from_config
    from ..sim.controller import controller_from_config
    from ..sim.loop import sim_controller_keywords
    from ..tune import design, validate
    from ..tune.optimise import optimise

    try:
        os.makedirs(args.out, exist_ok=True)
    except OSError as e:
        raise UserError(f"--out {args.out}: cannot create it ({e.strerror or e})") from None
    plant = plant_model_from_config(cfg)
    dt = 1.0 / cfg.hardware.control_rate_hz
    ctl = controller_from_config(cfg, plant, dt)
    if spec.start == "hand_set":   # the tuned gains start from the design rule
        from ..sim.controller import default_stab_gains
        hand = default_stab_gains(plant, dt, plant.gravity.dtype)
        ctl = dataclasses.replace(ctl, gains=ctl.gains._replace(
            **{k: getattr(hand, k) for k in spec.parameters}))
    delay = sim_controller_keywords(cfg.controller, dt)["control_delay_steps"]
    try:
        prob, figs_of, rho_step = design.build(spec, cfg, plant, ctl.gains, dt, delay)
    except ValueError as e:
        raise UserError(f"{args.spec}: {e}") from None
    config_note(cfg, base)
    fp = _fingerprint(args.spec, base)
    theta, history = optimise(prob, spec.optimizer, args.out, fingerprint=fp,
                              checkpoint_every=spec.checkpoint_every, restart=args.restart,
                              stop_after=stop_after)
    tuned = design.gains_of(prob, theta)
    # the predictor's parameters (outside the loop): gradients of its reference error
    from ..tune import predictor as tp
    kind = ctl.predictor
    pred_vals, pred_note, pred_tuned = None, "", None
    if kind in tp.TUNED:
        from ..sim.trajectories import DEFAULT_DISTANCE_M
        vs = spec.validation
        ik_every = int(round(cfg.hardware.control_rate_hz / vs.ik_rate_hz))
        q_star = tp.reference_angles(plant.chain, vs.trajectories, vs.duration_s, dt,
                                     DEFAULT_DISTANCE_M)
        pp0 = cfg.controller.predictor_params
        before, pred_vals, (e0, e1) = tp.tune_predictor(kind, pp0, q_star, ik_every, dt)
        pred_note = (f"`{kind}` parameters tuned by Adam on the mean squared reference error "
                     f"over the validation trajectories ({', '.join(vs.trajectories)}; exact "
                     f"IK of the target every control period, updates at {vs.ik_rate_hz:g} Hz): "
                     f"{before} → {pred_vals}, RMS reference error {e0 * 180 / 3.141592653589793:.4g}° "
                     f"→ {e1 * 180 / 3.141592653589793:.4g}°.")
        import jax.numpy as jnp
        n = plant.n_joints
        dtp = plant.gravity.dtype
        pred_tuned = ctl.predictor_params._replace(
            **{k: jnp.full(n, v, dtp) for k, v in pred_vals.items()})
    else:
        pred_note = (f"`{kind}` has no parameters to tune (alpha_beta and kalman do); "
                     f"the same predictor runs for every candidate.")
    text = validate.tuned_config_text(base, tuned, prob.names, args.spec, pred_vals)
    atomic_write(os.path.join(args.out, "tuned.yaml"), lambda fh: fh.write(text), text=True)
    load_config(os.path.join(args.out, "tuned.yaml"))   # what we wrote must load
    atomic_write(os.path.join(args.out, "history.json"),
                 lambda fh: json.dump(history, fh, indent=1), text=True)
    summary = {"steps": len(history), "loss_first": history[0]["loss"] if history else None,
               "loss_last": history[-1]["loss"] if history else None,
               "tuned": {k: np.asarray(getattr(tuned, k)).tolist() for k in prob.names},
               "hand_set": {k: np.asarray(getattr(ctl.gains, k)).tolist() for k in prob.names},
               "predictor": kind, "predictor_params": pred_vals}
    if not args.no_validate:
        budget = spec.optimizer.steps
        from ..tune import baselines as bl
        found = {"random search": bl.random_search(prob, budget, spec.baseline_seed),
                 "Nelder-Mead": bl.nelder_mead(prob, budget)}
        for name, (th, _, _) in found.items():
            if th is None:
                raise UserError(f"the {name} baseline found no finite loss in its budget; "
                                f"narrow bounds_factor")
        cands = {"hand-set": ctl.gains, "tuned": tuned}
        figs = {"hand-set": figs_of(prob.theta0), "tuned": figs_of(theta)}
        if spec.start == "hand_set":   # the config's own gains: what adopting would replace
            shipped = controller_from_config(cfg, plant, dt).gains
            cands["config"] = shipped
            figs["config"] = figs_of({k: np.log(np.asarray(getattr(shipped, k), np.float64))
                                      for k in prob.names})
        for name, (th, _, _) in found.items():
            cands[name], figs[name] = design.gains_of(prob, th), figs_of(th)
        margins = {name: prob.margins(g) for name, g in cands.items()}
        measured = None
        if spec.validation.sine_sweep:
            from ..analysis.margins import measure_margins
            print("tune: measuring the margins by sine sweeps (hand-set, tuned, config) ...")
            measured = {name: measure_margins(cfg, gains=cands[name])
                        for name in ("hand-set", "tuned", "config") if name in cands}
        print(f"tune: validating {len(cands)} gain sets in the full simulator ...")
        rows = validate.run_validation(cfg, plant, ctl, cands, spec.validation,
                                       predictors={"tuned": pred_tuned} if pred_tuned else None)
        base_losses = {name: (loss, losses) for name, (_, loss, losses) in found.items()}
        md, verdicts = validate.report_markdown(spec, args.spec, base, prob, history, cands,
                                                figs, base_losses, rows, spec.validation,
                                                budget, pred_note, margins, measured)
        atomic_write(os.path.join(args.out, "report.md"), lambda fh: fh.write(md), text=True)
        atomic_write(os.path.join(args.out, "validation.json"),
                     lambda fh: json.dump(rows, fh, indent=1), text=True)
        validate.loss_plot(os.path.join(args.out, "loss.png"), history, base_losses)
        summary.update(baseline_losses={k: v[0] for k, v in base_losses.items()},
                       verdicts=verdicts,
                       margins={name: [{k: v for k, v in m.items() if k != "nominal"}
                                       | {"nominal": m["nominal"]} for m in per]
                                for name, per in margins.items()},
                       measured_margins=measured)
    if args.json:
        print_json(summary)
    else:
        print(f"tune: loss {summary['loss_first']:.4g} → {summary['loss_last']:.4g} in "
              f"{summary['steps']} steps; wrote {os.path.join(args.out, 'tuned.yaml')}"
              + ("" if args.no_validate else f" and {os.path.join(args.out, 'report.md')}"))
    return 0
