"""Command-line interface: ``hbis <command> ...``.

Each sub-command lives in its own module of this package and exposes
``register(subparsers)``, which adds its parser and sets ``func`` to a callable
taking the parsed arguments and returning an exit code.  The modules import the
engine, the optimisers and the plotting libraries inside ``run``, so that building
the parser (``hbis --help``) stays fast.

Exit codes: 0 success; 1 a data or model error — errors raised by hbis
(:class:`hbis.errors.HbisError`) and by the operating system (a missing or unreadable
file) — printed as one line naming the file and the problem, without a traceback;
2 a usage error (argparse); 130 interrupted.
"""

from __future__ import annotations

import argparse
import shlex
import importlib
import math
import sys

from hbis.errors import ConfigError, HbisError

#: Sub-command modules, in the order ``hbis --help`` lists them.
COMMANDS = ("simulate", "solvers", "process", "earthquake", "identify", "diagnose")
#: Exit code of a data or model error (usage errors exit 2, as argparse does).
EXIT_ERROR = 1


def build_parser() -> argparse.ArgumentParser:
    """Return the top-level parser with every sub-command registered."""
    from hbis import __version__

    parser = argparse.ArgumentParser(
        prog="hbis",
        description="Simulate and identify hybrid base-isolated buildings.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        importlib.import_module(f"hbis.cli.{name}").register(sub)
    return parser


def checked_mass(mass_t: float | None) -> float | None:
    """The ``--mass`` option [t] of ``hbis identify`` and ``hbis diagnose``: None or a finite
    positive mass, checked before any work (ConfigError otherwise)."""
    if mass_t is not None and not (math.isfinite(mass_t) and mass_t > 0):
        raise ConfigError(f"--mass must be a positive number of tonnes, got {mass_t}")
    return mass_t


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (an OSError names its file: ``[Errno 2] ...: 'path'``)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def keep_freed_memory() -> bool:
    """Let the C library keep freed memory for reuse instead of handing it back to the system
    (glibc's ``mallopt``; returns False where there is none). The identification and the loop
    allocate and free arrays of a few hundred kB for every batch of candidates; by default each
    comes back as fresh pages, whose faults cost about a third of a batch's simulation
    (solvers_bench/loop_speed.py). A process setting, so the command sets it, not the library."""
    import ctypes
    import ctypes.util

    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c")).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
    # glibc's largest mmap threshold on 64-bit systems is 32 MiB; trim only above twice that
    return bool(mallopt(M_MMAP_THRESHOLD, 32 << 20)) and bool(mallopt(M_TRIM_THRESHOLD, 64 << 20))


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the process exit code."""
    keep_freed_memory()
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    args.command_line = shlex.join(["hbis", *argv])  # shown on the report pages
    try:
        return int(args.func(args) or 0)
    except (HbisError, OSError) as exc:
        print(f"hbis {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return EXIT_ERROR
    except KeyboardInterrupt:
        print(f"hbis {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
