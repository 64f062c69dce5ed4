"""Flights' windows read in parallel on Ray for ``fdi-train evaluate --ray``.

``iter_log_windows`` yields, in the flights' order, each log's ``(Timeline, Windows)`` from
``monitor.pipeline.window.log_windows`` (the one pipeline) as an ``Outcome``: read here one
after the other (``address`` None), or on a local Ray of 2 workers (``""``) or the cluster at
``address``, at most a few logs ahead so a large set never sits in memory at once. ``get()``
returns the windows or raises the log's own error (an ``FdiError`` for a bad log).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

from monitor.errors import FdiError
from monitor.pipeline.config import PipelineConfig
from monitor.report.onray import Outcome, ray_map


def _windows(job: tuple[str, PipelineConfig]) -> Any:
    from monitor.pipeline.window import log_windows

    return log_windows(job[0], job[1])


def iter_log_windows(
    paths: Sequence[str | Path], cfg: PipelineConfig, address: str | None = None
) -> Iterator[Outcome[Any]]:
    jobs = [(str(Path(p).resolve()), cfg) for p in paths]  # workers may run in another folder
    if address is None:
        for job in jobs:
            try:
                yield Outcome(_windows(job))
            except FdiError as exc:
                yield Outcome(None, str(exc), exc)
        return
    yield from ray_map(_windows, jobs, address=address or None)
