"""Shared command-line plumbing for the `chronofuse` and `simbench` console scripts.

Each subcommand lives in its own module exposing::

    def add_arguments(parser: argparse.ArgumentParser) -> None: ...
    def run(args: argparse.Namespace) -> int | None: ...

Exit codes (docs/CONTRACTS.md): 0 success, 2 bad arguments or bad input (one line on stderr, no traceback unless
``--debug``), 1 internal error. Modules are imported only when their subcommand runs, so ``--help`` is fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys
import traceback
from dataclasses import dataclass

from chronofuse.errors import InputError

__all__ = ["BAD_INPUT_ERRORS", "Subcommand", "build_parser", "run_cli"]

#: exceptions treated as bad input (exit 2) rather than internal errors (exit 1); a bare ValueError is a bug (exit 1):
#: code that rejects what the user gave raises `InputError`
BAD_INPUT_ERRORS: tuple[type[BaseException], ...] = (InputError, FileNotFoundError, NotADirectoryError,
                                                     IsADirectoryError, PermissionError)


@dataclass(frozen=True)
class Subcommand:
    """A lazily imported subcommand: `module` provides `add_arguments(parser)` and `run(args)`."""

    name: str
    module: str
    help: str


class _Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors are a single line and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")



def build_parser(prog: str, description: str, subcommands: list[Subcommand], argv: list[str]) -> _Parser:
    """Build the parser; only the module of the requested subcommand (or all, for --help listings) is imported."""
    parser = _Parser(prog=prog, description=description)
    parser.add_argument("--debug", action="store_true", help="show full tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    wanted = next((a for a in argv if not a.startswith("-")), None)
    for sc in subcommands:
        p = sub.add_parser(sc.name, help=sc.help, description=sc.help)
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help="show full tracebacks")
        if sc.name == wanted:
            mod = importlib.import_module(sc.module)
            mod.add_arguments(p)
            p.set_defaults(_run=mod.run)
    return parser


def run_cli(prog: str, description: str, subcommands: list[Subcommand], argv: list[str] | None = None) -> int:
    """Parse `argv`, run the subcommand and map exceptions to exit codes."""
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(prog, description, subcommands, argv)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    debug = bool(getattr(args, "debug", False))
    try:
        rc = args._run(args)
        return 0 if rc is None else int(rc)
    except KeyboardInterrupt:
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except BAD_INPUT_ERRORS as exc:
        if debug:
            traceback.print_exc()
        msg = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        print(f"{prog} {args.command}: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # internal error, exit 1
        if debug:
            traceback.print_exc()
        else:
            print(f"{prog} {args.command}: internal error: {type(exc).__name__}: {exc} (rerun with --debug)",
                  file=sys.stderr)
        return 1
