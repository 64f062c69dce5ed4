"""A vehicle's parameters through time: each value from the instant it applies.

A DataFlash log writes every parameter once at its start (``PARM`` records at the first
timestamps) and again whenever one is set; a telemetry log or a live link sends ``PARAM_VALUE``
messages. ``ParamTimeline`` keeps them in log order: the first value of each parameter holds
from the start of the log, each later record that changes it holds from its own time. A
parameter's final value (``LogData.params``) is the last record's and says nothing of when it
was set.

What the pipeline reads, and when it applies:

- ``SERVOn_FUNCTION`` (the motor map): from the instant it is set, so a motor switched to another
  function mid-flight leaves the map then (``monitor.pipeline.timeline.motor_epochs``);
- ``FRAME_CLASS`` / ``FRAME_TYPE`` / ``FRAME``: ArduPilot applies a frame change at the next boot,
  so the value at the start of the log holds for the whole log;
- ``MOT_PWM_MIN`` (a motor output's zero of effort) and ``LOG_DISARMED``: the value at the start.
"""

from __future__ import annotations

import re
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from monitor.logs.logdata import LogData

__all__ = ["ParamTimeline"]


@dataclass(frozen=True)
class ParamTimeline:
    """Parameters in force from the start (``initial``) and the later changes, in time order."""

    initial: Mapping[str, float]
    changes: tuple[tuple[float, str, float], ...] = ()  # (t_s, name, value), each a new value

    @classmethod
    def from_records(
        cls, records: Iterable[tuple[float, str, float]], final: Mapping[str, float] | None = None
    ) -> ParamTimeline:
        """From ``(t_s, name, value)`` records in log order; ``final`` (the last values) fills
        parameters the records lack (a log decoded without its records: constant parameters)."""
        recs = list(records)
        _, names, values = zip(*recs, strict=True) if recs else ((), (), ())
        # the first value of each name (the reversed dict keeps each name's first record)
        initial: dict[str, float] = dict(zip(names[::-1], values[::-1], strict=True))
        changes: list[tuple[float, str, float]] = []
        if len(initial) < len(recs):  # some name written more than once: follow those
            again = {name for name, n in Counter(names).items() if n > 1}
            current = {name: initial[name] for name in again}
            for t_s, name, value in recs:
                if name in again and value != current[name]:
                    current[name] = value
                    changes.append((t_s, name, value))
        if final:
            initial = {**final, **initial}  # a record's first value wins over the final one
        changes.sort(key=lambda c: c[0])  # stable: records of one instant keep their order
        return cls(initial, tuple(changes))

    @classmethod
    def from_log(cls, log: LogData) -> ParamTimeline:
        """The parameter timeline of a decoded log (its records, else its final values)."""
        return cls.from_records(log.param_records, log.params)

    def at(self, t_s: float) -> dict[str, float]:
        """The parameters in force at ``t_s`` (a change at ``t_s`` included)."""
        out = dict(self.initial)
        for t, name, value in self.changes:
            if t > t_s:
                break
            out[name] = value
        return out

    def epochs(self, reads: re.Pattern[str]) -> list[tuple[float, dict[str, float]]]:
        """``(t_start_s, parameters)`` for each span over which every parameter whose whole name
        ``reads`` matches keeps its value: the first starts at ``-inf``, the others at a change. Each
        span's parameters are the selected ones only."""
        chosen = {name: self.initial[name] for name in filter(reads.fullmatch, self.initial)}
        out: list[tuple[float, dict[str, float]]] = [(-float("inf"), chosen)]
        for t, name, value in self.changes:
            if not reads.fullmatch(name):
                continue
            params = dict(out[-1][1])
            params[name] = value
            if out[-1][0] == t:
                out[-1] = (t, params)  # several records at one instant: one epoch
            else:
                out.append((t, params))
        return out
