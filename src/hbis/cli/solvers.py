"""``hbis solvers``: list the per-step QP backends installed here."""

from __future__ import annotations

from hbis.engine.backends import ALIASES, BACKENDS


def register(sub) -> None:
    """Add the ``solvers`` sub-command."""
    p = sub.add_parser("solvers", help="list the available per-step QP backends")
    p.set_defaults(func=run)


def run(args) -> int:
    """Print one line per backend with its default options."""
    alias = {v: k for k, v in ALIASES.items()}
    for name, b in BACKENDS.items():
        kind = "exact" if b.exact else "iterative"
        extra = f" (alias {alias[name]})" if name in alias else ""
        opts = ", ".join(f"{k}={v}" for k, v in b.defaults.items()) or "-"
        print(f"{name:10s} {kind:9s} check_tol={b.check_tol:g}  defaults: {opts}{extra}")
    return 0
