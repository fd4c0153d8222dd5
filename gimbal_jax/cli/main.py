"""The ``gimbal-jax`` command line."""
from __future__ import annotations

import argparse
import os
import sys

import importlib

#: subcommand modules (``gimbal_jax.cli.<name>``, each with ``add_parser(sub)``), in
#: help order; a module not (yet) present is skipped.
COMMANDS = ("init", "solve", "simulate", "sweep", "tune", "report", "reproduce", "export",
            "bench", "hil")


class _Parser(argparse.ArgumentParser):
    """One line for a usage mistake (what is wrong and where to look), not the usage dump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = _Parser(prog="gimbal-jax",
                                description="IK, dynamics and closed-loop simulation of "
                                            "two-axis gimbals in JAX")
    p.add_argument("--version", action="version", version=f"gimbal-jax {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _commands():
        mod.add_parser(sub)
    return p


def _commands():
    for name in COMMANDS:
        try:
            yield importlib.import_module(f"gimbal_jax.cli.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"gimbal_jax.cli.{name}":
                raise


def main(argv=None) -> int:
    from ..base import GimbalJaxError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except GimbalJaxError as e:   # every user-facing error (gimbal_jax/__init__.py)
        msg = " ".join(str(e).split())
        print(f"gimbal-jax: error: {msg}", file=sys.stderr)
        return int(getattr(e, "exit_code", 2))
    except BrokenPipeError:  # output piped into e.g. `head`
        try:
            sys.stdout = open(os.devnull, "w")
        except OSError:
            pass
        return 0
    except KeyboardInterrupt:
        print("gimbal-jax: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
