"""``gimbal-jax sweep SPEC --out DIR``: run a sweep specification, resumably."""
from __future__ import annotations

from .common import (UserError, add_jax_flags, check_chunk, check_int, check_out_tree,
                     config_note, run_health, setup_jax)

#: what a sweep writes into --out (experiments/store.py)
OUT_FILES = ("manifest.json", "results.csv", "results.json", "traces.npz")
OUT_DIRS = ("chunks",)


def add_parser(sub) -> None:
    p = sub.add_parser("sweep", help="run a sweep spec (sweeps/*.yaml) into a folder",
                       description="Expand a sweep spec into cases, run them in compiled "
                                   "groups and store results chunk by chunk; rerun the same "
                                   "command to resume an interrupted sweep.")
    p.add_argument("spec", help="sweep YAML")
    p.add_argument("--out", help="output folder (required unless --dry-run)")
    p.add_argument("--dry-run", action="store_true",
                   help="print the case count, groups and an estimated time; run nothing")
    p.add_argument("--chunk", type=int, default=None, help="cases per chunk (default: spec's)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    d = p.add_argument_group(
        "several processes (jax.distributed)",
        "Start one process per host or GPU, each with the same command, --out on a shared "
        "folder and these flags; each computes its share of the chunks and process 0 merges "
        "them. Without the flags, a SLURM (srun) or Open MPI (mpirun) launch of several "
        "tasks is detected by jax.distributed.initialize() itself.")
    d.add_argument("--coordinator", metavar="HOST:PORT",
                   help="address of process 0's coordination service")
    d.add_argument("--num-processes", type=int, metavar="N", help="number of processes")
    d.add_argument("--process-id", type=int, metavar="I", help="this process, 0 … N-1")
    add_jax_flags(p)
    p.set_defaults(func=run)


#: most processes of one sweep
MAX_PROCESSES = 65536


def check_processes(args) -> None:
    """--coordinator, --num-processes and --process-id: all three or none (--dry-run
    needs only --num-processes)."""
    check_int("--num-processes", args.num_processes, 1, MAX_PROCESSES, "a process count")
    given = [f for f, v in (("--coordinator", args.coordinator),
                            ("--num-processes", args.num_processes),
                            ("--process-id", args.process_id)) if v is not None]
    if args.dry_run or not given:
        return
    if len(given) != 3:
        missing = [f for f in ("--coordinator", "--num-processes", "--process-id")
                   if f not in given]
        raise UserError(f"{given[0]} needs {' and '.join(missing)} too (every process gets "
                        f"the same --coordinator and --num-processes, and its own --process-id)")
    host, sep, port = args.coordinator.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise UserError(f"--coordinator {args.coordinator}: expected HOST:PORT, e.g. "
                        f"node0:12345")
    check_int("--process-id", args.process_id, 0, args.num_processes - 1, "a process index")


def _dry_run(args) -> int:
    import os

    from ..experiments.distributed import cluster_launch
    from ..experiments.run import (COMPILE_S, _n, chunk_cost, chunk_list, estimate_seconds, plan,
                                  shares)
    from ..experiments.store import chunk_path

    sp, base, cfg, groups = plan(args.spec)
    n = sum(len(g.rows) for g in groups)
    print(f"{args.spec}: {n} cases in {len(groups)} compiled groups "
          f"(base config {base})")
    for g in groups:
        print(f"  group {g.index}: {g.label}: {len(g.rows)} cases")
    est = estimate_seconds(groups, sp.simulation.duration_s)
    print(f"estimated time: about {est / 60:.1f} min on a 2-core CPU, compilation "
          f"included (a rough model; the progress bar gives the measured rate)")
    chunk = args.chunk or sp.chunk_size
    todo = chunk_list(groups, chunk)
    if args.out and os.path.isdir(args.out):   # a resume: only chunk files not there yet
        todo = [t for t in todo if not os.path.exists(chunk_path(args.out, t[0].index, t[1]))]
    count = args.num_processes
    if count is None:
        launch = cluster_launch()
        count = launch[1] if launch else 1
    print(f"{_n(len(todo), 'chunk')} of up to {chunk} cases to run, on {count} "
          f"process{'es' if count > 1 else ''}:")
    owner = shares(todo, sp.simulation.duration_s, count)
    for i in range(count):
        part = [t for t, o in zip(todo, owner) if o == i]
        labels = sorted({t[0].index for t in part})
        secs = COMPILE_S * len(labels) + sum(chunk_cost(g, len(rows), sp.simulation.duration_s)
                                             for g, _, rows in part)
        span = f"g{part[0][0].index}-c{part[0][1]} … g{part[-1][0].index}-c{part[-1][1]}" \
            if part else "nothing"
        print(f"  process {i}: {_n(len(part), 'chunk')} ({span}), {sum(len(t[2]) for t in part)} "
              f"cases, groups {','.join(map(str, labels)) or '-'}; about {secs / 60:.1f} min")
    return 0


def check_spec(spec_path: str):
    """The spec's base config through the plausibility rules, the sweep's ``plant.*``
    values through the same rules (config/plausibility.check_sweep_axes), a default
    without sound meaning refused; says which sections the base config left out.
    Returns (spec, base config path, config)."""
    from ..config import load_config
    from ..config.plausibility import check_sweep_axes
    from ..config.sections import check_sound_defaults
    from ..experiments.spec import load_spec

    sp, base = load_spec(spec_path)
    cfg = load_config(base)
    check_sound_defaults(cfg, base)
    check_sweep_axes(sp.axes, sp.mode, cfg, spec_path)
    return sp, base, cfg


def sweep_health(table, sp, cfg) -> str:
    """The run-health line over a sweep's result rows (cli/common.run_health)."""
    base = cfg.hardware.motor.rated_current_A   # unless an axis (config key or old name) sets it
    rated = [r.get("hardware.motor.rated_current_A", r.get("plant.rated_current", base))
             for r in table]
    metrics = {k: [r.get(k, float("nan")) for r in table]
               for k in ("saturated_steps", "current_peak_A", "current_rms_over_rated",
                         "winding_over_limit", "winding_rise_max_K")
               if any(k in r for r in table)}
    return run_health(metrics, duration_s=sp.simulation.duration_s,
                      steps_per_run=round(sp.simulation.duration_s
                                          * cfg.hardware.control_rate_hz),
                      scenarios=[r.get("scenario") for r in table], rated_current_A=rated)


def run(args) -> int:
    check_chunk("--chunk", args.chunk)
    check_processes(args)
    check_out_tree("--out", args.out, OUT_FILES, OUT_DIRS)
    sp, base, cfg = check_spec(args.spec)
    setup_jax(args)
    if args.dry_run:
        rc = _dry_run(args)
        config_note(cfg, base)
        return rc
    if not args.out:
        raise UserError("--out DIR is required (or use --dry-run)")
    from ..experiments.distributed import initialize
    from ..experiments.run import run_sweep

    procs = initialize(args.coordinator, args.num_processes, args.process_id)
    table = run_sweep(args.spec, args.out, progress=not args.quiet, chunk_size=args.chunk,
                      processes=procs)
    who = f"process {procs.index}/{procs.count}: " if procs.count > 1 else ""
    print(f"{who}{len(table)} cases → {args.out}/results.csv, results.json, traces.npz")
    if procs.index == 0:
        print(sweep_health(table, sp, cfg))
        config_note(cfg, base)
    return 0
