"""``fdi-train``: ``fit``, ``evaluate``, ``export``, ``ensemble`` models; ``dataset`` (caches)."""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Callable, Sequence

from monitor.errors import FdiError

SUBCOMMANDS = {
    "fit": "training.train:main",
    "evaluate": "training.evaluate:main",
    "export": "training.export:main",
    "dataset": "training.dataset:main",
    "ensemble": "training.ensemble:main",
}


def main(argv: Sequence[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s")
    if not args or args[0] not in SUBCOMMANDS:
        print(f"usage: fdi-train {{{','.join(SUBCOMMANDS)}}} ...", file=sys.stderr)
        return 2
    module, func = SUBCOMMANDS[args[0]].split(":")
    fn: Callable[[Sequence[str]], int] = getattr(importlib.import_module(module), func)
    try:
        return fn(args[1:])
    except FdiError as exc:
        print(f"fdi-train: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
