"""``fdi-sitl``: ``generate`` logs with labels, or ``fly`` a live MAVLink vehicle."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from monitor.cli import dispatch

SUBCOMMANDS = {
    "generate": "sitl.generate:main",
    "fly": "sitl.fly:main",
    "realism": "sitl.realism:main",
}


def main(argv: Sequence[str] | None = None) -> int:
    return dispatch("fdi-sitl", SUBCOMMANDS, argv)


if __name__ == "__main__":
    sys.exit(main())
