"""The ``fin-env`` command: thin argparse dispatch onto library functions.

Every sub-command prints a human-readable summary, or with ``--json`` one JSON object on stdout (the keys are a
contract other tools read). ``--out DIR`` writes figures (PNG) and time series (CSV). Errors in user input exit with
status 2 and one line naming the problem.

The package: ``parser`` (the argument parser), ``commands`` (one ``cmd_NAME`` per sub-command), ``common`` (output
and argument types); ``main`` here. Nothing outside the CLI imports it.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence

from fin_env.cli.parser import build_parser
from fin_env.config import ConfigError

__all__ = ["build_parser", "main"]


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fin-env`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except (ConfigError, ValueError) as exc:
        print(f"fin-env {args.command}: error: {exc}", file=sys.stderr)
        return 2
