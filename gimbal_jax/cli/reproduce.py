"""``gimbal-jax reproduce``: the paper's protocol → reports/paper/report.md with verdicts."""
from __future__ import annotations

import os
import shutil
import tempfile

from .common import UserError, add_jax_flags, setup_jax

#: embedded default size: finishes in ≤ 10 min on a 2-core CPU (bench sim)
DEFAULT_SEEDS = 3


def _repo() -> str:
    return os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))


def add_parser(sub) -> None:
    p = sub.add_parser("reproduce", help="run the paper's protocol and write the paper report")
    p.add_argument("--seeds", type=int, default=DEFAULT_SEEDS,
                   help=f"seeds per cell (default {DEFAULT_SEEDS}; more = tighter intervals)")
    p.add_argument("--spec", default=None, help="sweep spec (default sweeps/paper.yaml)")
    p.add_argument("--out", default=None, help="report folder (default reports/paper)")
    add_jax_flags(p)
    p.set_defaults(func=run)


def run(args) -> int:
    setup_jax(args)
    import yaml

    from ..experiments.claims import evaluate
    from ..experiments.report import latency, write_report
    from ..experiments.run import run_sweep
    from ..experiments.store import load_results

    if args.seeds < 2:
        raise UserError(f"--seeds must be ≥ 2 (paired statistics), got {args.seeds}")
    spec_path = args.spec or os.path.join(_repo(), "sweeps", "paper.yaml")
    out = args.out or os.path.join(_repo(), "reports", "paper")
    from ..config.loader import read_yaml
    data = read_yaml(spec_path)
    if not isinstance(data, dict):
        raise UserError(f"{spec_path}: expected a mapping")
    data["seeds"] = args.seeds
    base = data.get("base_config", "")
    if base and not os.path.isabs(base):
        data["base_config"] = os.path.normpath(os.path.join(os.path.dirname(
            os.path.abspath(spec_path)), base))
    os.makedirs(out, exist_ok=True)
    run_dir = os.path.join(out, f"run-seeds{args.seeds}")
    spec_file = os.path.join(out, f"paper-seeds{args.seeds}.yaml")
    with open(spec_file, "w") as fh:
        yaml.safe_dump(data, fh, sort_keys=False)
    print(f"reproduce: {spec_path} with {args.seeds} seeds → {run_dir}")
    run_sweep(spec_file, run_dir)
    rows = load_results(run_dir)
    lat = latency(sorted({r["solver"] for r in rows}))
    claims = evaluate(rows, lat)
    sec = ["## The paper's claims beside ours", "",
           "Verdict rules: an absolute number holds if it lies inside our 95 % CI of the mean; "
           "a relative claim holds if the paper's percentage lies inside our paired 95 % CI of "
           "the relative change, holds only in direction if our CI excludes zero on the "
           "paper's side.  Our plant constants are estimates (configs/gimbal/two_axis.yaml), "
           "nothing was tuned to the paper's figures.", "",
           "| claim | paper | ours | verdict |", "|---|---|---|---|"]
    sec += [f"| {' | '.join(c)} |" for c in claims]
    sec.append("")
    path = write_report(run_dir, title="Reproduction of the paper's simulation study",
                        extra_sections=sec)
    for name in os.listdir(run_dir):
        if name.endswith((".md", ".png")):
            shutil.copy2(os.path.join(run_dir, name), os.path.join(out, name))
    print(f"wrote {os.path.join(out, 'report.md')}")
    return 0
