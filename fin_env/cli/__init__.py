"""The ``fin-env`` command: thin argparse dispatch onto library functions.

Every sub-command prints a human-readable summary, or with ``--json`` one JSON object on stdout (the keys are a
contract other tools read). ``--out DIR`` writes figures (PNG) and time series (CSV). Errors in user input exit with
status 2 and one line naming the problem.

The package: ``parser`` (the argument parser), ``commands`` (one ``cmd_NAME`` per sub-command), ``common`` (output
and argument types); ``main`` here. Nothing outside the CLI imports it.

A ``SIGTERM`` (``kill``, a job scheduler's time limit) ends a command as Ctrl-C does, by an exception that unwinds
it: worker pools stop their workers, progress bars and files are closed. The exit status is 143 (128 + 15), as
for a process the signal ended.
"""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from typing import Any

from fin_env.cli.parser import build_parser
from fin_env.config import ConfigError

__all__ = ["build_parser", "main"]


@contextlib.contextmanager
def terminate_unwinds() -> Iterator[None]:
    """Within it, ``SIGTERM`` raises ``SystemExit(143)`` in the main thread; the previous handler is restored after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def stop(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    previous = signal.signal(signal.SIGTERM, stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``fin-env`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    with terminate_unwinds():
        try:
            return int(args.func(args))
        except (ConfigError, ValueError) as exc:
            print(f"fin-env {args.command}: error: {exc}", file=sys.stderr)
            return 2
