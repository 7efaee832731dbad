"""The `sea-opt` command line. Thin: parse, call the library, report.

Each subcommand lives in `sea_opt/commands/<name>.py` with `register(subparsers)`, which adds
its parser and sets `func(args) -> int`. User errors (`UserError`) print one message, no
traceback, and exit with status 2.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import re
import sys
import warnings
from collections.abc import Sequence

from .errors import Interrupted, UserError

COMMANDS = ("evaluate", "run", "report", "catalog", "fit", "simulate", "design")
"""Subcommand modules under sea_opt.commands, in the order `--help` lists them."""


_WRITE_ERRNOS = frozenset({errno.ENOSPC, errno.EDQUOT, errno.EROFS, errno.EACCES, errno.EPERM,
                           errno.EFBIG, errno.EIO})
"""Errors of the file system while writing (full disk, quota, read-only, permissions): one
message and exit 2; outputs are written atomically, so what was there is still there."""


class _Parser(argparse.ArgumentParser):
    """argparse with exit status 2 and one line for a bad flag: the message and where to find
    the usage (not the whole usage block)."""

    def error(self, message: str) -> None:  # noqa: D102
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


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
    with warnings.catch_warnings():
        # Out-of-range arithmetic is flagged per row in `status`; NumPy's RuntimeWarnings
        # (overflow, invalid value) are not messages for the user.
        warnings.simplefilter("ignore", RuntimeWarning)
        try:
            return int(args.func(args) or 0)
        except UserError as exc:
            print(f"sea-opt {args.command}: error: {plain_numbers(str(exc))}", file=sys.stderr)
            return 2
        except Interrupted as exc:
            print(f"sea-opt {args.command}: {exc.message}", file=sys.stderr)
            return 130
        except KeyboardInterrupt:
            print(f"sea-opt {args.command}: interrupted; no result was written (previous "
                  "results are untouched)", file=sys.stderr)
            return 130
        except BrokenPipeError:
            # The reader went away (`sea-opt catalog | head -1`): stop quietly, as cat does.
            _silence_stdout()
            return 141  # 128 + SIGPIPE, what a shell reports for a tool cut off this way
        except OSError as exc:
            if exc.errno not in _WRITE_ERRNOS:
                raise
            where = f"{exc.filename}: " if exc.filename else ""
            print(f"sea-opt {args.command}: error: {where}cannot write ({exc.strerror}); nothing "
                  "was replaced", file=sys.stderr)
            return 2


_NUMPY_SCALAR = re.compile(r"np\.(?:float|int|uint|complex)\d+\(([^()]*)\)|np\.(True|False)_")


def plain_numbers(message: str) -> str:
    """A message with NumPy scalar reprs (`np.float64(0.1)`, `np.True_`) as plain numbers."""
    return _NUMPY_SCALAR.sub(lambda m: m.group(1) if m.group(1) is not None else m.group(2),
                             message)


def _silence_stdout() -> None:
    """Point stdout at /dev/null so the interpreter's final flush does not raise again."""
    import os

    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError, AttributeError):
        pass


if __name__ == "__main__":
    sys.exit(main())
