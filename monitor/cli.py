"""The one subcommand dispatcher behind ``fdi-monitor``, ``fdi-sitl`` and ``fdi-train``.

Each subcommand is a ``"module:function"`` whose function takes the remaining argv and returns an
exit code; an ``FdiError`` becomes a one-line ``PROG: error: ...`` on stderr and exit code 2.
"""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Callable, Mapping, Sequence

from monitor.errors import FdiError

EXIT_INTERRUPTED = 130  # the shell's code for a process stopped by SIGINT


def dispatch(
    prog: str,
    subcommands: Mapping[str, str],
    argv: Sequence[str] | None,
    default: str | None = None,
) -> int:
    """Run the subcommand named by ``argv[0]`` (or ``default`` with all of argv)."""
    args = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args and args[0] in subcommands:
        target, rest = subcommands[args[0]], args[1:]
    elif default is not None:
        target, rest = default, args
    else:
        print(f"usage: {prog} {{{','.join(subcommands)}}} ...", file=sys.stderr)
        return 2
    module, func = target.split(":")
    fn: Callable[[Sequence[str]], int] = getattr(importlib.import_module(module), func)
    try:
        return fn(rest)
    except FdiError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return EXIT_INTERRUPTED
