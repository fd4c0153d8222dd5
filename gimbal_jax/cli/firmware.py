"""``gimbal-jax firmware``: write the device firmware tree for a gimbal config."""
from __future__ import annotations

from .common import UserError


def add_parser(sub) -> None:
    p = sub.add_parser("firmware", help="write the device firmware (C++ core + Teensy 4.1)",
                       description="Write the firmware tree into DIR: the portable C++17 core "
                                   "(codec, state machine, controllers), the Teensy 4.1 board "
                                   "layer with its README (wiring, build, flashing), and "
                                   "gjx_config.hpp, the config's constants (limits, encoder "
                                   "counts per rev and reduction, motor, gains, control rate, "
                                   "timing).")
    p.add_argument("dir", metavar="DIR", help="output folder")
    p.add_argument("--config", required=True, help="gimbal config YAML")
    p.add_argument("--gains", default=None, metavar="TUNED_YAML",
                   help="take the controller gains of this config (what `gimbal-jax tune` "
                        "writes, e.g. reports/tune/tuned.yaml)")
    p.add_argument("--solver", default=None, metavar="ARTIFACT",
                   help="an exported solver artifact (.npz, gimbal-jax export; hybrid, the "
                        "config's chain): build the sketch with its C++ solver so the board "
                        "solves SET_TARGET itself (on-board IK, hil --onboard-ik)")
    p.add_argument("--force", action="store_true", help="overwrite an existing tree")
    p.set_defaults(func=run)


def run(args) -> int:
    import os

    from ..firmware.generate import config_values, write_tree
    for k in ("config", "gains", "solver"):
        path = getattr(args, k)
        if path and not os.path.isfile(path):
            raise UserError(f"--{k} {path}: no such file")
    v = config_values(args.config, args.gains)
    files = write_tree(args.dir, args.config, args.gains, force=args.force, values=v,
                       solver_path=args.solver)
    print(f"{args.dir}: {len(files)} files (controller {v['controller']} at "
          f"{v['control_rate_hz']:g} Hz, {v['n']} joints"
          + (", on-board IK" if args.solver else "") + f"); build: see {args.dir}/README.md")
    return 0
