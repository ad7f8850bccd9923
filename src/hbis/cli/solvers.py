"""``hbis solvers [--json]``: list the per-step QP backends installed here."""

from __future__ import annotations

import argparse


def register(sub) -> None:
    """Add the ``solvers`` sub-command."""
    p = sub.add_parser("solvers", help="list the available per-step QP backends",
                       description="List the installed per-step QP backends with hbis's default options.")
    p.add_argument("--json", action="store_true",
                   help="print a JSON list: name, exact, compiled, check_tol, defaults, aliases, package, version")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Print one line per backend with its default options, or (``--json``) a JSON
    list of their descriptions (:class:`hbis.engine.backends.BackendInfo`)."""
    from dataclasses import asdict

    from hbis.engine.backends import available_backends, describe

    infos = [describe(name) for name in available_backends()]
    if getattr(args, "json", False):
        from hbis.io import strict_json

        print(strict_json.dumps([asdict(info) for info in infos], indent=2))
        return 0
    for b in infos:
        kind = "exact" if b.exact else "iterative"
        extra = f" (alias {', '.join(b.aliases)})" if b.aliases else ""
        opts = ", ".join(f"{k}={v}" for k, v in b.defaults.items()) or "-"
        print(f"{b.name:10s} {kind:9s} check_tol={b.check_tol:g}  defaults: {opts}{extra}")
    return 0
