"""The motor-failure detector (``monitor.model.failure``) beside the engine in the live daemon.

It is built once the engine knows the vehicle's frame and rotor channel (``Engine.configure``), from
the parameters the vehicle gave (SERVOn_FUNCTION, MOT_PWM_MIN/MAX, MOT_SPIN_MIN/MAX), and sees every
decoded sample and every parameter the vehicle sends afterwards. What it decides goes to the
callbacks at once: a failure is news the moment it is known, not at the next evaluated state.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

from monitor.daemon.engine import Engine
from monitor.logs.logdata import Sample
from monitor.model.failure import Failure, FailureConfig, FailureDetector

log = logging.getLogger(__name__)


class FailureWatch:
    def __init__(
        self,
        cfg: FailureConfig,
        on_failure: Callable[[Failure], None],
        on_clear: Callable[[list[int]], None],
    ) -> None:
        self.cfg = cfg
        self.on_failure, self.on_clear = on_failure, on_clear
        self.detector: FailureDetector | None = None
        self._t = -math.inf
        self._named: list[int] = []

    @property
    def failed(self) -> list[int]:
        """Motors named failed, in the order named."""
        return list(self._named)

    def push(self, s: Sample, engine: Engine) -> None:
        self._t = max(self._t, s.t_s)
        if not self.cfg.enabled:
            return
        if self.detector is None:
            if engine.frame is None or engine.channel is None:
                return
            self.detector = FailureDetector(engine.frame, self.cfg, engine.params)
            outputs = ",".join(map(str, self.detector.channels))
            log.info(
                "motor failure detection on: %s, motors on outputs %s", engine.frame.name, outputs
            )
        self._take(self.detector.push(s))

    def param(self, name: str, value: float) -> None:
        if self.detector is not None and math.isfinite(self._t):
            self._take(self.detector.set_param(self._t, name, value))

    def _take(self, found: list[Failure]) -> None:
        assert self.detector is not None
        if self._named and not self.detector.failed:  # disarmed: a new flight
            gone, self._named = self._named, []
            self.on_clear(gone)
        for f in found:
            if f.motor not in self._named:
                self._named.append(f.motor)
            self.on_failure(f)
