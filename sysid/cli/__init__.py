"""The ``sysid`` command line: a thin argparse layer over the library.

Each subcommand lives in its own module ``sysid/cli/<name>.py`` with two functions:
``register(subparsers)`` (adds its parser, with an example in its help) and ``run(args) -> int``.
:func:`main` is the only place where exceptions become messages: a :class:`~sysid.errors.SysIdError`
(or a bad command line) prints one line ``error: ...`` to stderr and returns 2; warnings print as
``warning: ...`` lines. Library code never prints or exits.

Tests call ``main([...])`` directly.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from collections.abc import Callable, Sequence

from sysid._version import __version__
from sysid.errors import SysIdError

__all__ = ["main", "build_parser", "COMMANDS"]

#: subcommand modules, in the order ``sysid --help`` lists them
COMMANDS: tuple[str, ...] = (
    "info",
    "signal",
    "plants",
    "generate",
    "datasets",
    "fit",
    "reduce",
    "estimate",
    "identify",
    "compare",
    "resid",
    "run",
    "view",
    "validate",
)


class UsageError(Exception):
    """A bad command line (argparse's complaint), turned into exit status 2 by :func:`main`."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser that raises instead of printing usage and exiting."""

    def error(self, message: str) -> None:  # type: ignore[override]
        raise UsageError(f"{message} (see '{self.prog} --help')")


def build_parser() -> Parser:
    """The top-level parser with every subcommand registered."""
    parser = Parser(
        prog="sysid",
        description="sysid-workbench: rig data -> identified, reduced and validated models.",
        epilog="Run 'sysid COMMAND --help' for a command's options and an example.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"sysid-workbench {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
    for name in COMMANDS:
        importlib.import_module(f"sysid.cli.{name}").register(sub)
    return parser


def _warning_printer() -> Callable[..., None]:
    """A ``warnings.showwarning`` that prints ``warning: MESSAGE`` once per distinct message (a
    filter warning at every sample of a record would otherwise print hundreds of times)."""
    seen: set[tuple[type, str]] = set()

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ANN001
        key = (category, str(message))
        if key not in seen:
            seen.add(key)
            print(f"warning: {message}", file=sys.stderr)

    return show


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit status (0 ok, 1 a verdict failed, 2 bad input, 130
    interrupted, 141 the reader of the output went away)."""
    parser = build_parser()
    old_show = warnings.showwarning
    warnings.showwarning = _warning_printer()
    try:
        try:
            args = parser.parse_args(None if argv is None else list(argv))
        except UsageError as exc:
            msg = str(exc)
            # unknown options reach the top-level parser: point to the command's own help
            cmd = next((a for a in (sys.argv[1:] if argv is None else argv) if a in COMMANDS), None)
            if cmd is not None:
                msg = msg.replace("(see 'sysid --help')", f"(see 'sysid {cmd} --help')")
            print(f"error: {msg}", file=sys.stderr)
            return 2
        if args.command is None:
            parser.print_help(sys.stderr)
            return 2
        try:
            status = int(args.func(args) or 0)
            sys.stdout.flush()  # inside the handler: a closed pipe is reported here, not at exit
            return status
        except BrokenPipeError:
            # the reader went away (``sysid plants X | head -1``): stop quietly, as other tools do;
            # stdout goes to devnull so that the interpreter's final flush cannot fail again
            devnull = os.open(os.devnull, os.O_WRONLY)
            os.dup2(devnull, sys.stdout.fileno())
            return 141  # 128 + SIGPIPE, as a shell reports a command its reader left
        except SysIdError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        except MemoryError:
            print("error: not enough memory for this request; ask for fewer samples or a smaller model",
                  file=sys.stderr)  # fmt: skip
            return 2
        except KeyboardInterrupt:
            print("error: interrupted", file=sys.stderr)
            return 130
    finally:
        warnings.showwarning = old_show


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
