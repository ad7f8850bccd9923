"""Command-line interface: ``hbis <command> ...``.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable
taking the parsed arguments and returning an exit code.  Errors raised by hbis
(:class:`hbis.errors.HbisError`) and by the operating system (missing files) are
printed as one message and give exit code 2; no traceback reaches the user.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hbis.errors import HbisError

#: Sub-command modules, in the order ``hbis --help`` lists them.
COMMANDS = ("simulate", "solvers", "process", "earthquake", "identify", "diagnose")


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every sub-command registered."""
    parser = argparse.ArgumentParser(
        prog="hbis",
        description="Simulate and identify hybrid base-isolated buildings.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"hbis.cli.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (HbisError, OSError) as exc:
        print(f"hbis {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"hbis {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
