"""``fdi-monitor``: the daemon (``fdi-monitor --connect URL``) and its tools (``inspect``, ...)."""

from __future__ import annotations

import sys
from collections.abc import Sequence

from monitor.cli import dispatch

# Subcommand -> "module:function" taking argv (without the subcommand) and returning an exit code.
SUBCOMMANDS = {
    "inspect": "monitor.inspect:main",
    "calibrate": "monitor.model.calibrate:main",
    "report": "monitor.report.cli:main",
    "fleet": "monitor.report.fleet:main",
}
DAEMON = "monitor.daemon.live:main"


def main(argv: Sequence[str] | None = None) -> int:
    return dispatch("fdi-monitor", SUBCOMMANDS, argv, default=DAEMON)


if __name__ == "__main__":
    sys.exit(main())
