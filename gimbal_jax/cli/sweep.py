"""``gimbal-jax sweep SPEC --out DIR``: run a sweep specification, resumably."""
from __future__ import annotations

from .common import UserError, add_jax_flags, check_chunk, check_out_tree, setup_jax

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
    add_jax_flags(p)
    p.set_defaults(func=run)


def run(args) -> int:
    check_chunk("--chunk", args.chunk)
    check_out_tree("--out", args.out, OUT_FILES, OUT_DIRS)
    setup_jax(args)
    from ..experiments.run import estimate_seconds, plan, run_sweep

    if args.dry_run:
        sp, base, cfg, groups = plan(args.spec)
        n = sum(len(g.rows) for g in groups)
        print(f"{args.spec}: {n} cases in {len(groups)} compiled groups "
              f"(base config {base})")
        for g in groups:
            print(f"  group {g.index}: {g.label}: {len(g.rows)} cases")
        est = estimate_seconds(groups, sp.simulation.duration_s)
        print(f"estimated time: about {est / 60:.1f} min on a 2-core CPU, compilation "
              f"included (a rough model; the progress bar gives the measured rate)")
        return 0
    if not args.out:
        raise UserError("--out DIR is required (or use --dry-run)")
    table = run_sweep(args.spec, args.out, progress=not args.quiet, chunk_size=args.chunk)
    print(f"{len(table)} cases → {args.out}/results.csv, results.json, traces.npz")
    return 0
