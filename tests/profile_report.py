"""Sum a ``GJX_TEST_PROFILE`` file (tests/conftest.py) per test file, heaviest first.

    GJX_TEST_PROFILE=/tmp/prof.jsonl python -m pytest -q
    python tests/profile_report.py /tmp/prof.jsonl [--tests 20]

Columns: wall and CPU seconds of the tests' own process, CPU seconds of the subprocesses
they started and waited for (commands, compilers, emulators; profiles that record it), XLA
compiles and their seconds; then the slowest single tests, then the call sites whose
compiles cost the most (summed over tests)."""
from __future__ import annotations

import argparse
import collections
import json


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("file")
    ap.add_argument("--tests", type=int, default=25, help="slowest single tests to list")
    ap.add_argument("--sites", type=int, default=25,
                    help="heaviest compile call sites to list (profiles that record them)")
    args = ap.parse_args(argv)
    rows = [json.loads(line) for line in open(args.file) if line.strip()]
    per = collections.defaultdict(lambda: [0, 0.0, 0.0, 0.0, 0, 0.0])
    for r in rows:
        p = per[r["file"]]
        p[0] += 1
        p[1] += r["wall_s"]
        p[2] += r["cpu_s"]
        p[3] += r.get("child_cpu_s", 0.0)
        p[4] += r["compiles"]
        p[5] += r["compile_s"]
    tot = [sum(p[i] for p in per.values()) for i in range(6)]
    print(f"{'file':40s} {'tests':>5s} {'wall s':>8s} {'cpu s':>8s} {'child s':>8s} "
          f"{'compiles':>8s} {'compile s':>9s}")
    for name, p in [*sorted(per.items(), key=lambda kv: -kv[1][1]), ("total", tot)]:
        print(f"{name:40s} {p[0]:5d} {p[1]:8.1f} {p[2]:8.1f} {p[3]:8.1f} {p[4]:8d} {p[5]:9.1f}")
    print()
    for r in sorted(rows, key=lambda r: -r["wall_s"])[:args.tests]:
        print(f"{r['wall_s']:7.1f} s {r['cpu_s']:7.1f} cpu {r.get('child_cpu_s', 0.0):6.1f} child "
              f"{r['compiles']:4d} compiles "
              f"{r['compile_s']:6.1f} s  {r['file']}::{r['test']}")
    sites = collections.defaultdict(lambda: [0.0, 0])
    for r in rows:
        for site, sec in r.get("sites", {}).items():
            sites[site][0] += sec
            sites[site][1] += 1
    if sites:
        print()
        print(f"{'compile s':>9s} {'tests':>5s}  call site (innermost gimbal_jax frame)")
        for site, (sec, n) in sorted(sites.items(), key=lambda kv: -kv[1][0])[:args.sites]:
            print(f"{sec:9.1f} {n:5d}  {site}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
