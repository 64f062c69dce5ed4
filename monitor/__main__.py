"""``fdi-monitor``: the daemon (``fdi-monitor --connect URL``) and its tools (``inspect``, ...)."""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Callable, Sequence

from monitor.errors import FdiError

# Subcommand -> "module:function" taking argv (without the subcommand) and returning an exit code.
SUBCOMMANDS = {
    "inspect": "monitor.inspect:main",
    "calibrate": "monitor.calibrate:main",
}
DAEMON = "monitor.daemon:main"


def _load(target: str) -> Callable[[Sequence[str]], int]:
    module, func = target.split(":")
    fn: Callable[[Sequence[str]], int] = getattr(importlib.import_module(module), func)
    return fn


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if args and args[0] in SUBCOMMANDS:
        target, rest = SUBCOMMANDS[args[0]], args[1:]
    else:
        target, rest = DAEMON, args
    try:
        return _load(target)(rest)
    except FdiError as exc:
        print(f"fdi-monitor: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
