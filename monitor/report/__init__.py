"""Post-flight reports and fleets of logs: ``fdi-monitor report`` and ``fdi-monitor fleet``.

``monitor.report.record`` replays a log through the daemon's own replay path
(``monitor.daemon.replay.run_replay`` on the ``Daemon``'s engine, exactly what
``fdi-monitor --connect LOG`` runs) and keeps every evaluated state plus the raw streams the
page plots. ``monitor.report.page`` draws it with Plotly into one self-contained HTML page
(``monitor.report.png`` the PNG summary with matplotlib); ``monitor.report.fleet`` replays many
logs on Ray. The plotting and cluster libraries are the ``fleet`` extra, never needed onboard:
they are imported only where used (:func:`require`), so ``import monitor`` and
``import monitor.report`` stay light.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from monitor.errors import FdiError

FLEET_EXTRA = "pip install '.[fleet]'"


class MissingExtraError(FdiError):
    """A library of the ``fleet`` extra is not installed."""


def require(module: str, what: str) -> ModuleType:
    """Import ``module`` (e.g. ``"plotly.graph_objects"``) or say which extra brings it."""
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        top = module.split(".")[0]
        raise MissingExtraError(
            f"{what} needs {top}, which is not installed ({exc}): {FLEET_EXTRA}"
        ) from None


__all__ = ["FLEET_EXTRA", "MissingExtraError", "require"]
