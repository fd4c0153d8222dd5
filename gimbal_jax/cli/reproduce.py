"""``gimbal-jax reproduce``: the paper's protocol → reports/paper/report.md with verdicts."""
from __future__ import annotations

import os
import shutil
import time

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
    p.add_argument("--no-moving-base", action="store_true",
                   help="skip the moving-base section (base profiles, isolation sweeps)")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="seconds per run in every sweep it runs (default: the specs' 8 s, "
                        "the paper's protocol).  Shorter runs check the whole pipeline "
                        "quickly, but the disturbances act in [1, 5] s: under 5 s the "
                        "figures do not test the paper's claims, and the report says so")
    p.add_argument("--resume", action="store_true",
                   help="keep the finished runs of existing output folders computed by this "
                        "same source (default: recompute every run, then compare the figures "
                        "with the ones the folder held before)")
    p.add_argument("--no-claim-studies", action="store_true",
                   help="skip the claims' own experiments (cold-start IK convergence and "
                        "complexity, three-axis, reversals and joint limits, the 20 deg/s + "
                        "impulse protocol in the simulator and the hardware loop)")
    add_jax_flags(p)
    p.set_defaults(func=run)


def _run_fresh_if_changed(spec_file: str, run_dir: str):
    """Run (or resume) a sweep into reproduce's own output folder; a folder left by a
    different spec, base config, precision, gimbal_jax/JAX version or gimbal_jax source
    (e.g. the committed report of older code) is generated output, so it is replaced
    rather than refused or resumed: the report is this code's."""
    from ..experiments.run import run_sweep
    from ..experiments.store import ForeignStore

    try:
        return run_sweep(spec_file, run_dir, fresh_source=True)
    except ForeignStore as e:
        why = str(e).split(";")[0].replace(f"{run_dir} ", "", 1)
        print(f"reproduce: {run_dir}: {why}; recomputing it")
        shutil.rmtree(run_dir)
        return run_sweep(spec_file, run_dir, fresh_source=True)


def _sweep(ledger, section: str, spec_file: str, run_dir: str):
    """Run one sweep for reproduce: recomputed from scratch by default (a folder of
    ours, with a manifest, is removed first), kept and resumed with ``--resume``
    (``ledger.resume``); its runs and wall time go to the ledger."""
    t0 = time.perf_counter()
    existed = os.path.isfile(os.path.join(run_dir, "manifest.json"))
    if ledger is not None and not ledger.resume and existed:
        shutil.rmtree(run_dir)
    rows = _run_fresh_if_changed(spec_file, run_dir)
    if ledger is not None:
        ledger.add(section, os.path.basename(run_dir), len(rows), time.perf_counter() - t0,
                   resumed=ledger.resume and existed)
    return rows


def _timed(ledger, section: str, what: str, runs: int, fn, unit: str = "runs"):
    """fn() with its runs (or IK solves: ``unit``) and wall time on the ledger (the sine
    sweeps, the hardware loop, the IK-only studies); ``runs`` may be a function of
    fn's result."""
    t0 = time.perf_counter()
    out = fn()
    if ledger is not None:
        ledger.add(section, what, runs(out) if callable(runs) else runs,
                   time.perf_counter() - t0, unit=unit)
    return out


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


def error_budget(out: str, duration: float | None = None, ledger=None) -> list[str]:
    """Run sweeps/error_budget.yaml and tabulate which terms dominate the LOS error."""
    import numpy as np

    spec = _budget_spec("error_budget", out, duration)
    rows = _sweep(ledger, "error budget", spec, os.path.join(out, "budget"))
    keys = ["hardware.gearhead.backlash_deg", "hardware.encoder.side", "sim.ik_rate_hz",
            "controller.predictor"]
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
        expand(sp, cfg.hardware.control_rate_hz, cfg.gimbal.n_joints, cfg.controller,
               config=cfg)
    except ConfigError as e:
        raise UserError(f"--duration {duration:g}: {os.path.basename(spec_path)}: "
                        f"{e.detail}") from None


def _stabilised_min_seeds() -> int:
    """Seeds per cell of the stabilised design's sweep: at least 8 distinct seeds (issue
    12) and enough pairs that its solver comparison (every solver against the hybrid, per
    scenario × trajectory, one Holm family) can reach 5 % (issue 28, stats.seeds_for_holm)."""
    from ..config.loader import read_yaml
    from ..experiments.stats import seeds_for_holm
    data = read_yaml(shipped_path("sweeps", "paper_stabilised.yaml"))
    tests = ((len(data.get("solvers", [])) - 1) * len(data.get("scenarios", []))
             * len(data.get("trajectories", [])))
    return max(8, seeds_for_holm(max(tests, 1)))


#: seeds per cell of the stabilised design's sweep
STABILISED_MIN_SEEDS = _stabilised_min_seeds()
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
                        duration: float | None = None, ledger=None) -> list[str]:
    """Run the stabilised design's sweeps and return its report sections."""
    from ..experiments import stabilised as stab
    from ..experiments.store import load_results

    n = max(seeds, STABILISED_MIN_SEEDS)
    spec_file = os.path.join(out, f"paper_stabilised-seeds{n}.yaml")
    run_dir = os.path.join(out, f"stabilised-seeds{n}")
    _prepare_spec(shipped_path("sweeps", "paper_stabilised.yaml"), n, out, spec_file, duration)
    print(f"reproduce: the stabilised design, {n} seeds → {run_dir}")
    _sweep(ledger, "stabilised design", spec_file, run_dir)
    rows = load_results(run_dir)
    md = stab.side_by_side(paper_rows, rows)
    tmd, _ = stab.targets(rows)
    md += tmd + stab.solver_comparison(rows)
    bspec = _budget_spec("error_budget_stabilised", out, duration)
    brows = _sweep(ledger, "stabilised design", bspec, os.path.join(out, "budget-stabilised"))
    keys = ["plant.backlash_width", "plant.encoder_counts_per_rev", "sim.prediction",
            "gains.k_ff", "gains.k_grav"]
    md += stab.budget(brows, keys, STAB_BUDGET_LABELS,
                      variants=stab.zip_variants(bspec, keys))
    return md


#: what the moving-base section writes into the report folder
def _iso_runs(n_freqs: int | None = None) -> int:
    """Simulations one isolation measurement runs: (frequencies + the rest run) × seeds."""
    from ..analysis.isolation import FREQUENCIES_HZ
    return ((len(FREQUENCIES_HZ) if n_freqs is None else n_freqs) + 1) * 2


MOVING_FILES = ("two_axis_stabilised-camera.yaml", "isolation.png", "isolation.json")
MOVING_DIRS = ("moving-base", "moving-base-stabilised", "delay-margin")
#: the camera tracker the moving-base targets ask for: 60 frames/s, one frame of latency
CAMERA_TRACKER = "  tracker: {kind: camera, frame_rate_hz: 60.0, latency_frames: 1}\n"


def _camera_config(out: str) -> str:
    """The stabilised config with the camera tracker, written into ``out``."""
    src = shipped_path("configs", "gimbal", "two_axis_stabilised.yaml")
    with open(src, encoding="utf-8") as fh:
        text = fh.read()
    if "\n  driver:\n" not in text:
        raise UserError(f"{src}: expected a hardware.driver section to put the tracker by")
    text = text.replace("\n  driver:\n", "\n" + CAMERA_TRACKER + "  driver:\n", 1)
    path = os.path.join(out, MOVING_FILES[0])
    atomic_write(path, lambda fh: fh.write(text), text=True)
    return path


def moving_base_sections(out: str, duration: float | None = None, ledger=None) -> list[str]:
    """Issue 28's "moving base" section: both designs under each base profile × S1–S3,
    the isolation curves, and the stabilised design against the targets."""
    import json

    import yaml

    from ..analysis import moving_base as mb
    from ..analysis.isolation import AMPLITUDES, isolation_table, measure_isolation
    from ..config import load_config
    from ..experiments.store import load_results

    designs, rows_by = {}, {}
    cam = _camera_config(out)
    for label, name, folder in (("paper", "moving_base", MOVING_DIRS[0]),
                                ("stabilised (camera tracker)", "moving_base_stabilised",
                                 MOVING_DIRS[1])):
        spec_file = os.path.join(out, f"{name}.yaml")
        _prepare_spec(shipped_path("sweeps", f"{name}.yaml"),
                      _spec_seeds(shipped_path("sweeps", f"{name}.yaml")), out, spec_file,
                      duration)
        if name.endswith("stabilised"):   # the stabilised design sees through the camera
            with open(spec_file, encoding="utf-8") as fh:
                data = yaml.safe_load(fh)
            data["base_config"] = os.path.basename(cam)
            atomic_write(spec_file, lambda fh: yaml.safe_dump(data, fh, sort_keys=False),
                         text=True)
        print(f"reproduce: moving base, {label} → {os.path.join(out, folder)}")
        _sweep(ledger, "moving base", spec_file, os.path.join(out, folder))
        rows_by[label] = load_results(os.path.join(out, folder))
        designs[label] = rows_by[label]
    dspec = _budget_spec("delay_margin_stabilised", out, duration)
    drows = _sweep(ledger, "moving base", dspec, os.path.join(out, MOVING_DIRS[2]))
    for r in drows:
        r["delay"] = "nominal" if float(r["controller.computation_delay_s"]) < 3e-4 \
            else "+1 period"
    print("reproduce: isolation sine sweeps (both designs)")
    iso = {}
    for label, cfg in (("paper design", shipped_path("configs", "gimbal", "two_axis.yaml")),
                       ("stabilised design",
                        shipped_path("configs", "gimbal", "two_axis_stabilised.yaml"))):
        th, w = AMPLITUDES[label]
        iso[label] = _timed(ledger, "moving base", f"isolation sine sweep, {label}",
                            _iso_runs(), lambda cfg=cfg, th=th, w=w: measure_isolation(
                                load_config(cfg), angle_deg=th, rate_deg_s=w))
    # what limits the stabilised design's high-frequency isolation: its base IMU's delay
    from ..config.loader import config_variant
    th, w = AMPLITUDES["stabilised design"]
    stab0 = config_variant(load_config(shipped_path("configs", "gimbal",
                                                    "two_axis_stabilised.yaml")),
                           {("hardware", "base_imu", "delay_s"): 0.0})
    iso_nodelay = _timed(ledger, "moving base", "isolation, base IMU delay 0", _iso_runs(2),
                         lambda: measure_isolation(stab0, freqs=(20.0, 200.0), angle_deg=th,
                                                   rate_deg_s=w))
    print("reproduce: loop margins by sine sweep (the stabilised design)")
    from ..analysis.margins import measure_margins
    stab_cfg = load_config(shipped_path("configs", "gimbal", "two_axis_stabilised.yaml"))
    from ..analysis.margins import FREQUENCIES_HZ as MARGIN_FREQS
    margins = _timed(ledger, "moving base", "loop margins by sine sweep",
                     len(MARGIN_FREQS) * stab_cfg.gimbal.n_joints,
                     lambda: measure_margins(stab_cfg))
    from ..tune.design import config_margins
    linear = config_margins(stab_cfg)
    atomic_write(os.path.join(out, MOVING_FILES[2]),
                 lambda fh: json.dump(iso, fh, indent=1), text=True)
    fig = mb.isolation_figure(iso, os.path.join(out, MOVING_FILES[1]))
    run_s = 8.0 if duration is None else duration
    md = ["## Moving base", "",
          "The platform moves: each shipped base-motion profile (gimbal_jax/data/"
          "base_profiles/: angular rate and linear acceleration PSDs, [E] with their "
          f"reasoning), hybrid IK at 50 Hz, circular target, {run_s:g} s runs, 8 distinct "
          "seeds per cell.  *Paper*: `two_axis.yaml` (no base IMU: the controller takes "
          "the base as fixed).  *Stabilised*: `two_axis_stabilised.yaml` with every "
          "unmodelled term of issue 28 on (400 Hz structural mode, gyro delay, "
          "misalignment, scale factor, g-sensitivity, encoder eccentricity, cable, "
          "cogging), its base IMU and the camera tracker (60 frames/s, 1 frame latency, "
          "0.1 px centroid noise).  Jitter: the RMS spread of the LOS error inside 33 ms "
          "exposures after the first 0.5 s; window mean: inside [1, 5] s; p99: of the "
          "trace after 0.5 s (sim/metrics.py).", ""]
    md += mb.profile_table(designs)
    md += ["### Isolation", "", f"![isolation]({fig})", "",
           "Base pitch and yaw sinusoids of amplitude min(θ_max, ω_max/2πf) each ("
           + "; ".join(f"{k}: θ_max {a:g}°, ω_max {b:g}°/s" for k, (a, b) in AMPLITUDES.items())
           + "), an inertially fixed target (the step trajectory after its step), "
           "4.5 s runs from the nonlinear simulator, the LOS error's RMS excess over the "
           "same seed at rest after 1.5 s, over the base angle's RMS (analysis/"
           "isolation.py, I1), mean of 2 seeds.  ≤: a bound (the excess below 5 % of the "
           "rest run's RMS).  The stabilised design with its ideal tracker here: the "
           "isolation target steps by 10°, out of the camera's 5° field of view.", ""]
    md += isolation_table(iso) + [""]
    md += ["### The stabilised design against the moving-base targets", ""]
    md += mb.targets(iso["stabilised design"], rows_by["stabilised (camera tracker)"], drows,
                     iso_nodelay=iso_nodelay, margins=margins, linear=linear)
    from ..analysis.margins import PROBE_V
    md += [f"Margins: the loop broken at each joint's motor voltage by a {PROBE_V:g} V sine "
           "(analysis/margins.py, M1: L = −V_c/V_a from lock-in sums over 2 s after 0.5 s, "
           "10–1500 Hz, 22 frequencies), through the nonlinear simulator with every "
           "unmodelled term on; the delay margin is PM / (360° f_c).  Beside each, the "
           "linear model's prediction (tune/linear.classical_margins: the same break "
           "point, nominal plant, docs/conventions.md#loop-margins; it leaves out the "
           "Coulomb friction, whose damping reads as extra phase margin in the sweep).", ""]
    return md


#: what the claims' own experiments write into the report folder (claim_studies)
STUDY_DIRS = ("ik-study", "three-axis", "reversals-limits", "protocol-20dps", "protocol-20dps-hil")
STUDY_FILES = ("three_axis.yaml", "reversals_limits.yaml", "protocol_20dps.yaml")
REPRO_FILES = ("figures.json", "reproduction.md")


def run(args) -> int:
    from ..experiments import reproduction as repro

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
                                  f"paper_stabilised-seeds{n_stab}.yaml") + extra
                   + MOVING_FILES + ("moving_base.yaml", "moving_base_stabilised.yaml")
                   + STUDY_FILES + REPRO_FILES,
                   (os.path.basename(run_dir), "budget", stab_dir, "budget-stabilised")
                   + MOVING_DIRS + STUDY_DIRS)
    for sweep_dir in (run_dir, os.path.join(out, "budget"), os.path.join(out, stab_dir),
                      os.path.join(out, "budget-stabilised")):
        check_out_tree("--out", sweep_dir, OUT_FILES + ("report.md",), OUT_DIRS)
    setup_jax(args)

    from ..base import source_digest
    from ..experiments import claims as C
    from ..experiments.report import latency, write_report
    from ..experiments.store import load_results
    from ..experiments.verdicts import RULE

    spec_path = args.spec or shipped_path("sweeps", "paper.yaml")
    # every spec checked (sizes included) before anything is written
    _spec_data(spec_path, args.seeds, dur)
    for name in ("error_budget",) + (() if args.no_stabilised else ("error_budget_stabilised",)):
        if dur is not None:
            path = shipped_path("sweeps", f"{name}.yaml")
            _spec_data(path, _spec_seeds(path), dur)
    if not args.no_stabilised:
        _spec_data(shipped_path("sweeps", "paper_stabilised.yaml"), n_stab, dur)
    if not args.no_claim_studies:
        for name, n in study_seeds(args.seeds).items():
            _spec_data(shipped_path("sweeps", f"{name}.yaml"), n, dur)
    try:
        os.makedirs(out, exist_ok=True)
    except OSError as e:
        raise UserError(f"--out {out}: cannot create it ({e.strerror or e})") from None
    # the figures this folder held before (the committed report, in a checkout)
    committed = repro.read(os.path.join(out, repro.FIGURES))
    ledger = repro.Ledger(resume=args.resume)
    print("reproduce: " + ("resuming the finished runs of existing folders (--resume)"
                           if args.resume else "computing every run fresh (--resume keeps "
                           "finished runs)"))
    _prepare_spec(spec_path, args.seeds, out, spec_file, dur)
    print(f"reproduce: {spec_path} with {args.seeds} seeds → {run_dir}")
    _sweep(ledger, "paper protocol", spec_file, run_dir)
    rows = load_results(run_dir)
    lat = _timed(ledger, "paper protocol", "single-solve latency (IK alone, per solver)",
                 lambda lat: sum(v["n"] for v in lat.values()),
                 lambda: latency(sorted({r["solver"] for r in rows})), unit="IK solves")
    short = [] if dur is None else [
        f"**Runs of {dur:g} s (`--duration {dur:g}`), not the paper's 8 s.**  A quick check of "
        "the pipeline: the disturbances act in [1, 5] s, so "
        + ("these runs see none of them and " if dur <= 1.0 else "")
        + "the figures below do not test the paper's claims.", ""]
    later = error_budget(out, dur, ledger)
    stab_rows = []
    if not args.no_stabilised:
        later += stabilised_sections(out, args.seeds, rows, dur, ledger)
        stab_rows = load_results(os.path.join(out, stab_dir))
    studies, extra_claims, skipped = [], [], {}
    if args.no_claim_studies:
        skipped = {src: "left out (--no-claim-studies)" for src in set(C.SOURCES.values())}
    else:
        studies, extra_claims, skipped = claim_studies(out, args.seeds, dur, ledger, rows,
                                                       run_dir)
    if not args.no_moving_base:
        later += moving_base_sections(out, dur, ledger)
    claims = C.table(C.evaluate(rows, lat), C.evaluate(stab_rows, design="stabilised"),
                     extra_claims, skipped)
    tally = C.counts(claims)
    sec = short + ["## The paper's claims beside ours", "", RULE, "",
                   f"{len(claims) - 2} claims of the study (experiments/claims.py's registry, "
                   "every quantitative or comparative claim we found in it): "
                   + ", ".join(f"{n} {k}" for k, n in sorted(tally.items(), key=lambda t: -t[1]))
                   + ".  The *stabilised design* column gives the verdict on "
                   "`two_axis_stabilised.yaml` where it differs (bold) from the paper design's.  "
                   "Our plant constants are estimates (configs/gimbal/two_axis.yaml), nothing was "
                   "tuned to the paper's figures.", ""] + claims + [""]
    sec += studies + later
    # does it reproduce?  every figure of the sweep folders, beside the ones held before
    names = [os.path.basename(run_dir), "budget", stab_dir, "budget-stabilised",
             *MOVING_DIRS, *STUDY_DIRS]
    fresh = repro.figures_of(repro.folder_rows(out, names))
    source = source_digest()
    summary, full = repro.compare(committed, fresh, source)
    sec += ["## Reproduction: runs, cost, and the figures beside the committed ones", "",
            f"This report was computed by gimbal_jax source {source}: **{ledger.runs} "
            f"closed-loop runs** (simulator and hardware loop) and {ledger.solves} IK-only "
            f"solves "
            + ("(resumed folders kept their finished runs: `--resume`)." if args.resume else
               "(every one computed by this invocation; `--resume` keeps finished runs)."), ""]
    sec += ledger.table() + [""] + summary + [""]
    atomic_write(os.path.join(out, "reproduction.md"), lambda fh: fh.write(
        "# Committed figures against this run's\n\n" + "\n".join(summary + [""] + full) + "\n"),
        text=True)
    repro.write(os.path.join(out, repro.FIGURES), source, ledger.runs, fresh)
    write_report(run_dir, title="Reproduction of the paper's simulation study",
                 extra_sections=sec, latency_ms=lat)   # the claims' measurement, not a second
    for name in os.listdir(run_dir):
        if name.endswith((".md", ".png")):
            shutil.copy2(os.path.join(run_dir, name), os.path.join(out, name))
    print(f"reproduce: {ledger.runs} closed-loop runs, {ledger.solves} IK-only solves; "
          + summary[0].split("(rule")[0].strip())
    print(f"wrote {os.path.join(out, 'report.md')}")
    return 0


def _study_sweep(ledger, name: str, folder: str, seeds: int, out: str,
                 duration: float | None):
    """Prepare the shipped ``sweeps/<name>.yaml`` with ``seeds`` (and ``duration``) in
    ``out`` and run it into ``out/folder``; returns its rows."""
    from ..experiments.store import load_results
    spec_file = os.path.join(out, f"{name}.yaml")
    _prepare_spec(shipped_path("sweeps", f"{name}.yaml"), seeds, out, spec_file, duration)
    print(f"reproduce: {name} ({seeds} seeds) → {os.path.join(out, folder)}")
    _sweep(ledger, "claim studies", spec_file, os.path.join(out, folder))
    return load_results(os.path.join(out, folder))


def study_seeds(seeds: int) -> dict:
    """Seeds per cell of each claim-study sweep: ``--seeds`` for the paper protocol's
    analogues (three axes, reversals and limits), at least the spec's own for the
    20 °/s + impulse protocol (its SD row needs runs)."""
    return {"three_axis": seeds, "reversals_limits": seeds,
            "protocol_20dps": max(seeds, _spec_seeds(shipped_path("sweeps",
                                                                  "protocol_20dps.yaml")))}


def claim_studies(out: str, seeds: int, duration: float | None, ledger, paper_rows,
                  figure_dir: str):
    """The claims' own experiments (issue 29, gimbal_jax/studies/): returns (report
    sections, claim rows, {source: why it did not run}).  ``figure_dir``: where the
    report's figures go (the paper run's folder, copied beside report.md)."""
    from ..config import load_config
    from ..studies import ik_study, ik_workspace, protocol20, workspace_claims

    md = ["## The claims' own experiments", "",
          "Each experiment below answers rows of the claims table (their ids in "
          "parentheses); runs and wall time are in the cost table at the end.", ""]
    rows: list[dict] = []
    # claims 1, 5, 7: cold-start IK convergence, complexity
    d = os.path.join(out, "ik-study")
    conv = _timed(ledger, "claim studies", "cold-start IK convergence",
                  _ik_solves(shipped_path("sweeps", "ik_convergence.yaml")),
                  lambda: ik_study.run_convergence(shipped_path("sweeps", "ik_convergence.yaml"),
                                                   d), unit="IK solves")
    comp = _timed(ledger, "claim studies", "IK time and work against n, N, G",
                  lambda comp: int(comp.get("cost", {}).get("solves", 0)),
                  lambda: ik_study.run_complexity(shipped_path("sweeps", "ik_complexity.yaml"),
                                                  d), unit="IK solves")
    md += ik_study.section(conv, comp, figure_dir)
    rows += ik_study.claim_rows(conv, comp)
    # claims 2-4: three axes, reversals and joint limits, the IK-only workspace check
    n = study_seeds(seeds)
    three = _study_sweep(ledger, "three_axis", "three-axis", n["three_axis"], out, duration)
    rdir = os.path.join(out, "reversals-limits")
    revlim = workspace_claims.with_trace_oscillation(
        _study_sweep(ledger, "reversals_limits", "reversals-limits", n["reversals_limits"],
                     out, duration), rdir)
    two_cfg = shipped_path("configs", "gimbal", "two_axis.yaml")
    three_cfg = shipped_path("configs", "gimbal", "three_axis.yaml")
    load_config(three_cfg)   # a broken shipped config fails here, with its file named
    ws = _timed(ledger, "claim studies", "IK-only workspace, limits, 2 vs 3 axes", _ws_solves,
                lambda: ik_workspace.ik_workspace(
                    two_cfg, three_cfg, track_duration_s=8.0 if duration is None else duration),
                unit="IK solves")
    from ..experiments.store import atomic_write_json
    from ..base import json_safe
    atomic_write_json(os.path.join(rdir, "ik_workspace.json"), json_safe(ws))
    md += workspace_claims.section(paper_rows, three, revlim, ws)
    rows += workspace_claims.claim_rows(paper_rows, three, revlim, ws)
    # claim 8: the 20 °/s + impulse protocol, simulator and hardware loop
    t0 = time.perf_counter()
    sim = _study_sweep(ledger, "protocol_20dps", "protocol-20dps", n["protocol_20dps"], out,
                       duration)
    sim_s = time.perf_counter() - t0
    hdir = os.path.join(out, "protocol-20dps-hil")
    hil = _timed(ledger, "claim studies", "20 °/s + impulse over the hardware loop",
                 n["protocol_20dps"], lambda: protocol20.run_hil_protocol(
                     hdir, seeds=n["protocol_20dps"],
                     duration_s=8.0 if duration is None else duration,
                     progress=lambda line: print(f"reproduce: hil: {line}")))
    md += protocol20.section(sim, hil, sim_wall_s=sim_s,
                             hil_wall_s=ledger.entries[-1]["seconds"])
    rows += protocol20.claim_rows(sim, hil)
    return md, rows, {}


def _ws_solves(ws: dict) -> int:
    """IK solves of the workspace check: runs × (grid + near-limit targets) × solvers ×
    (cold + warm) on two axes, and again on three for the timing."""
    st = ws.get("settings", {})
    per = int(st.get("grid_targets") or 0) + int(st.get("near_limit_targets") or 0)
    return int(st.get("seeds", 0)) * per * len(ws.get("spread", {})) * 2


def _ik_solves(spec_path: str) -> int:
    """Solves the convergence study makes (targets × solvers), from its spec."""
    from ..studies.ik_study import load_convergence_spec
    sp, _ = load_convergence_spec(spec_path)
    return int(sp.targets.count) * (len(sp.solvers) + 1)
