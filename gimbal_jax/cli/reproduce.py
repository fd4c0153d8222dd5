"""``gimbal-jax reproduce``: the paper's protocol → reports/paper/report.md with verdicts."""
from __future__ import annotations

import os
import shutil

from .common import (UserError, add_jax_flags, atomic_write, check_duration, check_out_tree,
                     check_seeds, checkout_root, setup_jax, shipped_path)
from .sweep import OUT_DIRS, OUT_FILES

#: embedded default size: finishes in ≤ 10 min on a 2-core CPU (bench sim)
DEFAULT_SEEDS = 3


def _reports_root() -> str:
    """Where the paper report goes by default: the checkout's reports/, or ./reports for
    an installed package run from elsewhere."""
    root = checkout_root()
    return os.path.join(root, "reports") if root is not None else os.path.abspath("reports")


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run the paper's protocol and write the paper report")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS,
                   help=f"seeds per cell (default {DEFAULT_SEEDS}; more = tighter intervals)")
    p.add_argument("--spec", default=None, help="sweep spec (default sweeps/paper.yaml)")
    p.add_argument("--out", default=None, help="report folder (default reports/paper)")
    p.add_argument("--no-stabilised", action="store_true",
                   help="skip the stabilised design (two_axis_stabilised.yaml) sections")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds per run in every sweep it runs (default: the specs' 8 s, "
                        "the paper's protocol).  Shorter runs check the whole pipeline "
                        "quickly, but the disturbances act in [1, 5] s: under 5 s the "
                        "figures do not test the paper's claims, and the report says so")
    add_jax_flags(p)
    p.set_defaults(func=run)


def _run_fresh_if_changed(spec_file: str, run_dir: str):
    """Run (or resume) a sweep into reproduce's own output folder; a folder left by a
    different spec, base config, precision or gimbal_jax/JAX version (e.g. the committed
    report of an older version) is generated output, so it is replaced rather than
    refused."""
    from ..experiments.run import run_sweep
    from ..experiments.store import ForeignStore

    try:
        return run_sweep(spec_file, run_dir)
    except ForeignStore as e:
        why = str(e).split(";")[0].replace(f"{run_dir} ", "", 1)
        print(f"reproduce: {run_dir}: {why}; recomputing it")
        shutil.rmtree(run_dir)
        return run_sweep(spec_file, run_dir)


BUDGET_LABELS = ["default (paper hardware, IK 50 Hz held)", "no backlash", "encoder on the load",
                 "IK at 1 kHz", "constant-velocity reference", "all four removed"]


def _budget_spec(name: str, out: str, duration: float | None) -> str:
    """The shipped budget spec, or with ``--duration`` a copy written into ``out``."""
    spec = shipped_path("sweeps", f"{name}.yaml")
    if duration is None:
        return spec
    spec_file = os.path.join(out, _duration_spec_name(name, duration))
    _prepare_spec(spec, _spec_seeds(spec), out, spec_file, duration)
    return spec_file


def _spec_seeds(spec_path: str) -> int:
    from ..config.loader import read_yaml
    data = read_yaml(spec_path)
    return data.get("seeds", 1) if isinstance(data, dict) else 1


def _duration_spec_name(name: str, duration: float) -> str:
    return f"{name}-{duration:g}s.yaml"


def error_budget(out: str, duration: float | None = None) -> list[str]:
    """Run sweeps/error_budget.yaml and tabulate which terms dominate the LOS error."""
    import numpy as np

    spec = _budget_spec("error_budget", out, duration)
    rows = _run_fresh_if_changed(spec, os.path.join(out, "budget"))
    keys = ["plant.backlash_width", "plant.encoder_on_motor", "sim.ik_rate_hz", "sim.prediction"]
    from ..experiments.stabilised import _same, zip_variants
    variants = zip_variants(spec, keys)   # the spec's order (rows come by compiled group)
    scen = ("none", "S1", "S2", "S3")
    md = ["## Error budget: which terms dominate", "",
          "Mean LOS error (deg) of the closed loop with one term removed at a time "
          f"(`sweeps/error_budget.yaml`: analytic IK, circular trajectory, 4 seeds, "
          f"{8.0 if duration is None else duration:g} s), true "
          "and as the encoders see it.  The IK solvers' own errors (< 1e-4 rad = 0.006°) are "
          "far below these figures, which is why all solvers track alike here.", "",
          "| variant | " + " | ".join(scen) + " | " + " | ".join(f"{s} (encoder)" for s in scen)
          + " |", "|---" * (1 + 2 * len(scen)) + "|"]
    for i, v in enumerate(variants):
        cells = []
        for metric in ("los_error_deg", "encoder_los_error_deg"):
            for sc in scen:
                x = [r[metric] for r in rows if all(_same(r[k], a) for k, a in zip(keys, v))
                     and r["scenario"] == sc]
                cells.append(f"{np.mean(x):.3g}" if x else "–")
        label = BUDGET_LABELS[i] if i < len(BUDGET_LABELS) else str(v)
        md.append(f"| {label} | {' | '.join(cells)} |")
    md += ["", "Where a disturbance lowers the *true* error of a row with backlash (S1's slow "
               "sinusoid, S2's noise), it preloads the gear against one flank: the load stops "
               "wandering in the free play the motor encoder cannot see.  Without backlash every "
               "disturbance raises the error, and the encoders see every disturbance raise it "
               "in every row (tests/test_sim.py checks both).", ""]
    return md


def _check_size(data: dict, spec_path: str, seeds: int) -> None:
    """The spec with ``--seeds`` must be valid and within the case limits (limits.py),
    checked before the output folder or the generated spec is written."""
    from ..config.schema import ConfigError, parse
    from ..experiments.expand import count_cases
    from ..experiments.spec import SweepSpec

    try:
        sp = parse(SweepSpec, data)
    except ConfigError as e:
        raise e.with_file(spec_path) from None
    try:
        count_cases(sp)
    except ConfigError as e:
        raise UserError(f"--seeds {seeds}: {e.detail}") from None


def _check_duration_plan(data: dict, spec_path: str, duration: float) -> None:
    """``--duration`` must make every group of the spec a valid run (a whole number of
    IK periods of each IK rate in it), checked by planning the sweep before writing."""
    from ..config import load_config
    from ..config.schema import ConfigError, parse
    from ..experiments.expand import expand
    from ..experiments.spec import SweepSpec

    sp = parse(SweepSpec, data)
    cfg = load_config(os.path.join(os.path.dirname(os.path.abspath(spec_path)),
                                   sp.base_config))
    try:
        expand(sp, cfg.hardware.control_rate_hz, cfg.gimbal.n_joints, cfg.controller)
    except ConfigError as e:
        raise UserError(f"--duration {duration:g}: {os.path.basename(spec_path)}: "
                        f"{e.detail}") from None


#: seeds per cell of the stabilised design's sweep (issue 12: ≥ 8 distinct seeds)
STABILISED_MIN_SEEDS = 8
STAB_BUDGET_LABELS = ["as designed (stabilised, tuned)", "1° free play at the axis (a gearhead)",
                      "paper's encoder resolution (4096 × 4) on the axis",
                      "setpoint held between IK updates", "no rate/acceleration feed-forward",
                      "no gravity/friction feed-forward"]


def _spec_data(spec_path: str, seeds: int, duration: float | None = None) -> dict:
    """The spec with ``seeds`` (and ``duration`` s per run), checked (valid, within the
    size limits)."""
    from ..config.loader import read_yaml
    data = read_yaml(spec_path)
    if not isinstance(data, dict):
        raise UserError(f"{spec_path}: expected a mapping")
    data["seeds"] = seeds
    if duration is not None:
        sim = data.get("simulation")
        data["simulation"] = dict(sim if isinstance(sim, dict) else {}, duration_s=duration)
    _check_size(data, spec_path, seeds)
    if duration is not None:
        _check_duration_plan(data, spec_path, duration)
    return data


def _prepare_spec(spec_path: str, seeds: int, out: str, spec_file: str,
                  duration: float | None = None) -> None:
    """Write ``spec_file``: the shipped spec with ``seeds``, its base config relative to
    ``out`` (the sweep's fingerprint then does not depend on where the checkout lives)."""
    import yaml

    data = _spec_data(spec_path, seeds, duration)
    base = data.get("base_config", "")
    if base and not os.path.isabs(base):
        absolute = os.path.join(os.path.dirname(os.path.abspath(spec_path)), base)
        data["base_config"] = os.path.relpath(absolute, os.path.abspath(out))
    atomic_write(spec_file, lambda fh: yaml.safe_dump(data, fh, sort_keys=False), text=True)


def stabilised_sections(out: str, seeds: int, paper_rows,
                        duration: float | None = None) -> list[str]:
    """Run the stabilised design's sweeps and return its report sections."""
    from ..experiments import stabilised as stab
    from ..experiments.store import load_results

    n = max(seeds, STABILISED_MIN_SEEDS)
    spec_file = os.path.join(out, f"paper_stabilised-seeds{n}.yaml")
    run_dir = os.path.join(out, f"stabilised-seeds{n}")
    _prepare_spec(shipped_path("sweeps", "paper_stabilised.yaml"), n, out, spec_file, duration)
    print(f"reproduce: the stabilised design, {n} seeds → {run_dir}")
    _run_fresh_if_changed(spec_file, run_dir)
    rows = load_results(run_dir)
    md = stab.side_by_side(paper_rows, rows)
    tmd, _ = stab.targets(rows)
    md += tmd + stab.solver_comparison(rows)
    bspec = _budget_spec("error_budget_stabilised", out, duration)
    brows = _run_fresh_if_changed(bspec, os.path.join(out, "budget-stabilised"))
    keys = ["plant.backlash_width", "plant.encoder_counts_per_rev", "sim.prediction",
            "gains.k_ff", "gains.k_grav"]
    md += stab.budget(brows, keys, STAB_BUDGET_LABELS,
                      variants=stab.zip_variants(bspec, keys))
    return md


def run(args) -> int:
    check_seeds("--seeds", args.seeds)  # 1 still pairs solvers over 12 cells
    check_duration("--duration", args.duration)
    dur = args.duration
    out = args.out or os.path.join(_reports_root(), "paper")
    run_dir = os.path.join(out, f"run-seeds{args.seeds}")
    spec_file = os.path.join(out, f"paper-seeds{args.seeds}.yaml")
    n_stab = max(args.seeds, STABILISED_MIN_SEEDS)
    stab_dir = f"stabilised-seeds{n_stab}"
    extra = () if dur is None else tuple(_duration_spec_name(n, dur) for n in (
        "error_budget", "error_budget_stabilised"))
    check_out_tree("--out", out, (os.path.basename(spec_file), "report.md",
                                  f"paper_stabilised-seeds{n_stab}.yaml") + extra,
                   (os.path.basename(run_dir), "budget", stab_dir, "budget-stabilised"))
    for sweep_dir in (run_dir, os.path.join(out, "budget"), os.path.join(out, stab_dir),
                      os.path.join(out, "budget-stabilised")):
        check_out_tree("--out", sweep_dir, OUT_FILES + ("report.md",), OUT_DIRS)
    setup_jax(args)

    from ..experiments.claims import evaluate
    from ..experiments.report import latency, write_report
    from ..experiments.store import load_results

    spec_path = args.spec or shipped_path("sweeps", "paper.yaml")
    # every spec checked (sizes included) before anything is written
    _spec_data(spec_path, args.seeds, dur)
    for name in ("error_budget",) + (() if args.no_stabilised else ("error_budget_stabilised",)):
        if dur is not None:
            path = shipped_path("sweeps", f"{name}.yaml")
            _spec_data(path, _spec_seeds(path), dur)
    if not args.no_stabilised:
        _spec_data(shipped_path("sweeps", "paper_stabilised.yaml"), n_stab, dur)
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise UserError(f"--out {out}: cannot create it ({e.strerror or e})") from None
    _prepare_spec(spec_path, args.seeds, out, spec_file, dur)
    print(f"reproduce: {spec_path} with {args.seeds} seeds → {run_dir}")
    _run_fresh_if_changed(spec_file, run_dir)
    rows = load_results(run_dir)
    lat = latency(sorted({r["solver"] for r in rows}))
    claims = evaluate(rows, lat)
    short = [] if dur is None else [
        f"**Runs of {dur:g} s (`--duration {dur:g}`), not the paper's 8 s.**  A quick check of "
        "the pipeline: the disturbances act in [1, 5] s, so "
        + ("these runs see none of them and " if dur <= 1.0 else "")
        + "the figures below do not test the paper's claims.", ""]
    sec = short + ["## The paper's claims beside ours", "",
           "Verdict rules: an absolute number holds if it lies inside our nominal 95 % CI of the mean; "
           "a relative claim holds if the paper's percentage lies inside our paired nominal 95 % CI of "
           "the relative change, holds only in direction if our CI excludes zero on the "
           "paper's side.  Our plant constants are estimates (configs/gimbal/two_axis.yaml), "
           "nothing was tuned to the paper's figures.", "",
           "| claim | paper | ours | verdict |", "|---|---|---|---|"]
    sec += [f"| {' | '.join(c)} |" for c in claims]
    sec.append("")
    sec += error_budget(out, dur)
    if not args.no_stabilised:
        sec += stabilised_sections(out, args.seeds, rows, dur)
    write_report(run_dir, title="Reproduction of the paper's simulation study",
                 extra_sections=sec, latency_ms=lat)   # the claims' measurement, not a second
    for name in os.listdir(run_dir):
        if name.endswith((".md", ".png")):
            shutil.copy2(os.path.join(run_dir, name), os.path.join(out, name))
    print(f"wrote {os.path.join(out, 'report.md')}")
    return 0
