"""The ``gimbal-jax`` command line."""
from __future__ import annotations

import argparse
import contextlib
import os
import sys

import importlib

#: subcommand modules (``gimbal_jax.cli.<name>``, each with ``add_parser(sub)``), in
#: help order; a module not (yet) present is skipped.
COMMANDS = ("init", "solve", "simulate", "sweep", "tune", "linearise", "report", "reproduce",
            "export", "bench", "hil", "firmware")


class _Parser(argparse.ArgumentParser):
    """One line for a usage mistake (what is wrong and where to look), not the usage dump."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


class HelpFormatter(argparse.HelpFormatter):
    """Every option's default in ``--help`` (as argparse's ArgumentDefaultsHelpFormatter),
    except where there is none to show (None, a false flag) or the help states it."""

    def _get_help_string(self, action):
        text = action.help or ""
        d = action.default
        if ("%(default)" in text or "default" in text.lower() or d is None or d is False
                or d is argparse.SUPPRESS or not (action.option_strings or action.nargs in
                                                  (argparse.OPTIONAL, argparse.ZERO_OR_MORE))):
            return text
        return f"{text} (default: %(default)s)" if text else "default: %(default)s"


class _SubParsers(argparse._SubParsersAction):
    """Sub-commands (and theirs) get :class:`HelpFormatter` unless they name another."""

    def add_parser(self, name, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        p = super().add_parser(name, **kwargs)
        p.register("action", "parsers", _SubParsers)
        return p


def _show_defaults(parser) -> None:
    """An option with a default but no help text gets one (argparse prints nothing for
    it otherwise), so every default shows; then the sub-commands'."""
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sp in a.choices.values():
                _show_defaults(sp)
        elif a.help is None and a.option_strings and a.default not in (None, False) \
                and a.default is not argparse.SUPPRESS:
            a.help = "default: %(default)s"


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    p = _Parser(prog="gimbal-jax",
                                description="IK, dynamics and closed-loop simulation of "
                                            "two-axis gimbals in JAX")
    p.add_argument("--version", action="version", version=f"gimbal-jax {__version__}")
    p.register("action", "parsers", _SubParsers)
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    for mod in _commands():
        mod.add_parser(sub)
    _show_defaults(p)
    return p


def _commands():
    for name in COMMANDS:
        try:
            yield importlib.import_module(f"gimbal_jax.cli.{name}")
        except ModuleNotFoundError as e:
            if e.name != f"gimbal_jax.cli.{name}":
                raise


@contextlib.contextmanager
def _warnings_as_lines():
    """Plausibility warnings (config/plausibility.py) as one ``gimbal-jax: warning: …``
    line each on stderr, each shown once per command; other warnings as Python shows them."""
    import warnings

    from ..config.plausibility import PlausibilityWarning

    with warnings.catch_warnings():
        warnings.simplefilter("default", PlausibilityWarning)
        shown = warnings.showwarning

        def show(message, category, filename, lineno, file=None, line=None):
            if issubclass(category, PlausibilityWarning):
                print(f"gimbal-jax: warning: {' '.join(str(message).split())}",
                      file=sys.stderr, flush=True)
            else:
                shown(message, category, filename, lineno, file, line)

        warnings.showwarning = show
        yield


def main(argv=None) -> int:
    from ..base import GimbalJaxError

    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with _warnings_as_lines():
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
