"""The `sea-opt` command line. Thin: parse, call the library, report.

Each subcommand lives in `sea_opt/commands/<name>.py` with `register(subparsers)`, which adds
its parser and sets `func(args) -> int`. User errors (`UserError`) print one message, no
traceback, and exit with status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from .errors import UserError

COMMANDS = ("evaluate", "run", "catalog", "fit", "simulate", "design")
"""Subcommand modules under sea_opt.commands, in the order `--help` lists them."""


class _Parser(argparse.ArgumentParser):
    """argparse with exit status 2 and a one-line message for bad flags (its own default is 2)."""

    def error(self, message: str) -> None:  # noqa: D102
        self.print_usage(sys.stderr)
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="sea-opt",
        description="Design series elastic actuators with the Robinson et al. (1999) model: "
                    "evaluate candidates in bulk, run design studies, simulate, and fit "
                    "plant parameters from logs.",
        epilog="example: sea-opt run studies/robinson1999-paper.toml\n"
               "run 'sea-opt COMMAND --help' for each command's options and an example.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.required = True
    for name in COMMANDS:
        importlib.import_module(f"sea_opt.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"sea-opt {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"sea-opt {args.command}: interrupted; nothing was written", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
