"""``threedarm``: the headless command line (contract: docs/session-format.md).

Each subcommand lives in its own module ``threedarm_gui.cli.cmd_<name>`` with
``register(subparsers)``, which adds a parser whose ``func(args) -> int`` runs it; only the
command that runs is imported. Errors a user can act on are raised as
``UserError`` (``cli.errors``) and printed as one line on stderr.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import sys
import warnings
from collections.abc import Iterator, Sequence
from types import ModuleType

from threedarm_gui.blas_threads import one_blas_thread

one_blas_thread()  # before any command imports numpy

from threedarm_gui import __version__  # noqa: E402
from threedarm_gui.cli.commands import COMMANDS  # noqa: E402
from threedarm_gui.cli.errors import UserError  # noqa: E402

__all__ = ["COMMANDS", "UserError", "build_parser", "command_module", "main"]


def command_module(name: str) -> ModuleType:
    """The module of subcommand ``name`` (one of ``COMMANDS``), imported now: a command
    does not pay for the imports of the others (scipy, asyncio, the simulator, plotting)."""
    if name not in COMMANDS:
        raise ValueError(f"unknown command {name!r}")
    return importlib.import_module(f"threedarm_gui.cli.cmd_{name.replace('-', '_')}")


def build_parser(only: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser of every subcommand, or of the ``only`` ones (their modules alone are
    imported)."""
    parser = argparse.ArgumentParser(
        prog="threedarm",
        description="3DArm: inertial upper-limb tracking from two IMUs (headless tools).",
    )
    parser.add_argument("--version", action="version", version=f"threedarm {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS if only is None else only:
        command_module(name).register(sub)
    return parser


@contextlib.contextmanager
def _one_line_warnings(command: str) -> Iterator[None]:
    """While a command runs: Python warnings as one ``threedarm CMD: warning:`` line on
    stderr, and no numpy floating-point warnings (the commands report bad data in their
    own words; numpy's lines only preceded those messages)."""
    import numpy as np

    def show(message: Warning | str, *_: object, **__: object) -> None:
        print(f"threedarm {command}: warning: {message}", file=sys.stderr)

    saved = warnings.showwarning
    warnings.showwarning = show
    try:
        with np.errstate(all="ignore"):
            yield
    finally:
        warnings.showwarning = saved


def main(argv: Sequence[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # A known command first: import it alone; anything else (--help, a typo) needs them all.
    chosen = argv[0] if argv and argv[0] in COMMANDS else None
    parser = build_parser(None if chosen is None else (chosen,))
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        with _one_line_warnings(args.command):
            return int(args.func(args))
    except UserError as exc:
        print(f"threedarm {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except OSError as exc:
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"threedarm {args.command}: error: {where}{exc.strerror or exc}", file=sys.stderr)
        return 1
    except ValueError as exc:
        # Anything else the input can cause still gets one line, never a traceback.
        print(f"threedarm {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    # Run through the package module so UserError is the class the commands raise (executed
    # as __main__, this file would define a second one and its errors would escape).
    from threedarm_gui.cli.main import main as _main

    sys.exit(_main())
