"""``fdi-train``: ``fit``, ``evaluate``, ``export`` and ``ensemble`` models, fit their damage
``response`` correction; ``dataset`` builds window caches; ``crazypad`` is a method check on real
flights."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from monitor.cli import dispatch

SUBCOMMANDS = {
    "fit": "training.train:main",
    "evaluate": "training.evaluate:main",
    "export": "training.export:main",
    "dataset": "training.dataset:main",
    "ensemble": "training.ensemble:main",
    "response": "training.response:main",
    "crazypad": "training.crazypad:main",
}


def main(argv: Sequence[str] | None = None) -> int:
    return dispatch("fdi-train", SUBCOMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
