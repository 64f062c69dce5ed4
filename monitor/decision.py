"""The alert rule: per-rotor HEALTHY / SUSPECT / FAULT from the model's severities.

One rule for the live daemon and for offline evaluation (``fdi-train evaluate`` calls
:func:`run_alert_rule` on a whole time series), so a false-alarm rate measured offline is the
daemon's own.

Per rotor, with ``w`` = ``warning_severity``, ``c`` = ``critical_severity`` and ``h`` =
``hysteresis``:

- HEALTHY -> SUSPECT once the severity has stayed ``>= w`` for ``warning_min_s``;
- -> FAULT once it has stayed ``>= c`` for ``critical_min_s`` (from HEALTHY or SUSPECT);
- FAULT -> SUSPECT once it has stayed ``< c - h`` for ``clear_min_s``, and SUSPECT -> HEALTHY once
  it has stayed ``< w - h`` for ``clear_min_s``.

"Stayed" means on every valid update in between. An invalid update (stale, incomplete or
out-of-domain inputs) makes the monitor UNKNOWN, keeps every rotor's state and restarts every dwell
timer: missing data never reads as healthy, and never completes a transition.

The severity the rule sees, and the monitor publishes, is the model's estimate averaged over the
last ``smooth_s`` seconds of vehicle time (:class:`SeverityFilter`; the interval is that average
plus and minus the average half-width). One window's estimate moves with the manoeuvre inside it;
the average of the estimates of the last second (ten windows at 10 Hz) is what the evaluation
scores (``fdi-train evaluate`` calls :func:`smooth_series`, the same filter) and what the pilot
sees. An invalid update, or time
going backwards, empties the filter: no estimate outlives a gap.

A model whose estimates are noisier than the default levels allow (motor outputs on a real
vehicle: docs/frames.md, "The noise floor of motor outputs") carries its own levels on its card
(``alert_levels``: ``warning_severity``, ``smooth_s``, chosen on its validation flights by
``training.alertlevels``). :meth:`DecisionConfig.for_model` applies them, unless the config says
``from_model: false``; the critical level is raised to the warning level where that is higher.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from enum import Enum
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.errors import ConfigError
from monitor.validate import flag, number

MAX_SMOOTH_S = 30.0
_TIME_EPS_S = 1e-6  # estimates exactly smooth_s old have left the average


class RotorState(Enum):
    """One rotor's health; the value is what ``fdi_rotor_state`` exports."""

    HEALTHY = 0
    SUSPECT = 1
    FAULT = 2

    @property
    def level(self) -> str:
        """The alert level name used in STATUSTEXT and ``fdi_alerts_total{level}``."""
        return _LEVELS[self]


_LEVELS = {
    RotorState.HEALTHY: "healthy",
    RotorState.SUSPECT: "warning",
    RotorState.FAULT: "critical",
}


class MonitorState(Enum):
    """The whole monitor: UNKNOWN when its inputs cannot be judged, else its worst rotor."""

    UNKNOWN = -1
    HEALTHY = 0
    SUSPECT = 1
    FAULT = 2


@dataclass(frozen=True)
class DecisionConfig:
    """Thresholds as severity fractions (0.05 = 5 % of blade span), durations in seconds."""

    warning_severity: float = 0.05
    critical_severity: float = 0.15
    hysteresis: float = 0.02
    warning_min_s: float = 2.0
    critical_min_s: float = 2.0
    clear_min_s: float = 5.0
    smooth_s: float = 1.0  # 0: each window's estimate alone
    from_model: bool = True  # the model card's alert_levels replace MODEL_LEVELS (for_model)

    def __post_init__(self) -> None:
        number(self, "decision", "warning_severity", "critical_severity", "hysteresis", lo=0, hi=1)
        number(self, "decision", "smooth_s", lo=0.0, hi=MAX_SMOOTH_S)
        number(self, "decision", "warning_min_s", "critical_min_s", "clear_min_s", lo=0.0)
        flag(self, "decision", "from_model")
        if self.warning_severity <= 0.0:
            raise ConfigError("decision.warning_severity: must be > 0")
        if self.critical_severity < self.warning_severity:
            raise ConfigError(
                f"decision.critical_severity: {self.critical_severity} is below "
                f"decision.warning_severity {self.warning_severity}"
            )
        if self.hysteresis >= self.warning_severity:
            raise ConfigError(
                f"decision.hysteresis: {self.hysteresis} must be below "
                f"decision.warning_severity {self.warning_severity}"
            )

    def for_model(self, levels: Mapping[str, Any]) -> DecisionConfig:
        """The rule for a model whose card names ``levels`` (its ``alert_levels``): those of
        ``MODEL_LEVELS`` it holds replace this config's, unless ``from_model`` is false; the
        critical level is at least the warning level. A bad card value is a ``ConfigError``."""
        given = {k: levels[k] for k in MODEL_LEVELS if levels.get(k) is not None}
        if not self.from_model or not given:
            return self
        try:
            new = {k: float(v) for k, v in given.items()}
        except (TypeError, ValueError):
            raise ConfigError(f"model alert_levels: expected numbers, got {given!r}") from None
        return self.with_levels(**new)

    def with_levels(
        self,
        warning_severity: float | None = None,
        critical_severity: float | None = None,
        smooth_s: float | None = None,
    ) -> DecisionConfig:
        """This rule with the levels given replaced; the critical level is at least the
        warning level."""
        warning = self.warning_severity if warning_severity is None else warning_severity
        critical = self.critical_severity if critical_severity is None else critical_severity
        return replace(
            self,
            warning_severity=warning,
            critical_severity=max(critical, warning),
            smooth_s=self.smooth_s if smooth_s is None else smooth_s,
        )


MODEL_LEVELS = ("warning_severity", "critical_severity", "smooth_s")  # what a card may set


@dataclass(frozen=True)
class Transition:
    """A rotor changed state. ``rotor`` is the ArduPilot motor number (1-based)."""

    t_s: float
    rotor: int
    old: RotorState
    new: RotorState
    severity: float

    @property
    def is_alert(self) -> bool:
        """A rise (HEALTHY -> SUSPECT, -> FAULT); falls are recoveries."""
        return self.new.value > self.old.value


@dataclass(frozen=True)
class Decision:
    t_s: float
    rotor_states: tuple[RotorState, ...]  # (R,)
    monitor_state: MonitorState
    transitions: tuple[Transition, ...]  # what changed at this update
    monitor_changed: bool  # monitor_state differs from the previous update's


class AlertRule:
    """Stateful per-rotor decision; feed it every evaluated state in time order."""

    def __init__(self, cfg: DecisionConfig, rotor_count: int) -> None:
        if rotor_count < 1:
            raise ValueError(f"rotor_count must be >= 1, got {rotor_count}")
        self.cfg = cfg
        self.rotor_count = rotor_count
        self._levels = [0] * rotor_count
        # per rotor, per level 1..2 (index 0 unused): since when the condition holds, or None
        self._above: list[list[float | None]] = [[None, None, None] for _ in range(rotor_count)]
        self._below: list[list[float | None]] = [[None, None, None] for _ in range(rotor_count)]
        self._monitor = MonitorState.UNKNOWN
        self._last_t: float | None = None

    @property
    def rotor_states(self) -> tuple[RotorState, ...]:
        return tuple(RotorState(v) for v in self._levels)

    @property
    def monitor_state(self) -> MonitorState:
        return self._monitor

    def reconfigure(self, cfg: DecisionConfig) -> None:
        """New thresholds (SIGHUP); states are kept, dwell timers restart."""
        self.cfg = cfg
        self._reset_timers()

    def _reset_timers(self) -> None:
        for r in range(self.rotor_count):
            self._above[r] = [None, None, None]
            self._below[r] = [None, None, None]

    def update(self, t_s: float, severity: npt.ArrayLike | None, valid: bool) -> Decision:
        """One evaluated state. ``severity`` (R,) fractions; ignored when ``valid`` is False."""
        if self._last_t is not None and t_s < self._last_t:
            # time went backwards (vehicle reboot, new replay segment): nothing carries over
            self._reset_timers()
        self._last_t = t_s
        prev_monitor = self._monitor
        sev: npt.NDArray[np.float64] | None = None
        if valid and severity is not None:
            sev = np.asarray(severity, dtype=np.float64).reshape(-1)
            if sev.shape[0] != self.rotor_count:
                raise ValueError(f"severity has {sev.shape[0]} rotors, expected {self.rotor_count}")
            if not np.all(np.isfinite(sev)):
                sev = None
        if sev is None:
            self._reset_timers()
            self._monitor = MonitorState.UNKNOWN
            return Decision(
                t_s, self.rotor_states, self._monitor, (), prev_monitor != self._monitor
            )
        cfg = self.cfg
        up = (0.0, cfg.warning_severity, cfg.critical_severity)
        enter_s = (0.0, cfg.warning_min_s, cfg.critical_min_s)
        transitions: list[Transition] = []
        for r in range(self.rotor_count):
            s = float(sev[r])
            above, below = self._above[r], self._below[r]
            for k in (1, 2):
                if s >= up[k]:
                    above[k] = t_s if above[k] is None else above[k]
                else:
                    above[k] = None
                if s < up[k] - cfg.hysteresis:
                    below[k] = t_s if below[k] is None else below[k]
                else:
                    below[k] = None
            old = level = self._levels[r]
            for k in (2, 1):
                since = above[k]
                if level < k and since is not None and t_s - since >= enter_s[k]:
                    level = k
                    break
            if level == old:
                while level > 0:
                    since = below[level]
                    if since is not None and t_s - since >= cfg.clear_min_s:
                        level -= 1
                    else:
                        break
            if level != old:
                self._levels[r] = level
                transitions.append(
                    Transition(t_s, r + 1, RotorState(old), RotorState(level), round(s, 6))
                )
        self._monitor = MonitorState(max(self._levels))
        return Decision(
            t_s, self.rotor_states, self._monitor, tuple(transitions), prev_monitor != self._monitor
        )


class SeverityFilter:
    """The mean of the estimates of the last ``smooth_s`` seconds (see the module docstring).

    ``update(t, severity, lo, hi)`` returns the averaged ``(severity, lo, hi)``, each (R,); an
    estimate stays in the average while it is less than ``smooth_s`` old (``smooth_s`` 0: only the
    latest, returned as it came). The interval is the averaged severity plus and minus the averaged
    upper half-width ``hi - severity``, clipped to [0, 1] as one window's is: averaging the clipped
    lower bounds instead would lift them off zero on a healthy rotor whenever one window of the
    second read a little damage. ``reset()`` on an invalid update; time going backwards resets
    too."""

    def __init__(self, smooth_s: float) -> None:
        self.smooth_s = float(smooth_s)
        self._t: deque[float] = deque()
        self._v: deque[npt.NDArray[np.float64]] = deque()  # (2, R): severity, hi - severity

    def reset(self) -> None:
        self._t.clear()
        self._v.clear()

    def update(
        self, t_s: float, severity: npt.ArrayLike, lo: npt.ArrayLike, hi: npt.ArrayLike
    ) -> tuple[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]]:
        sev, lo_a, hi_a = (np.asarray(a, dtype=np.float64).reshape(-1) for a in (severity, lo, hi))
        v = np.stack([sev, hi_a - sev])
        if self._t and (t_s < self._t[-1] or self._v[-1].shape != v.shape):
            self.reset()
        self._t.append(float(t_s))
        self._v.append(v)
        while len(self._t) > 1 and t_s - self._t[0] >= self.smooth_s - _TIME_EPS_S:
            self._t.popleft()
            self._v.popleft()
        if len(self._v) == 1:
            return sev, lo_a, hi_a
        # a fresh mean each update (a running sum would drift over weeks of flight)
        mean, upper = np.mean(np.stack(self._v), axis=0)
        return mean, np.clip(mean - upper, 0.0, 1.0), np.clip(mean + upper, 0.0, 1.0)


def smooth_series(
    smooth_s: float,
    t_s: npt.ArrayLike,
    severity: npt.ArrayLike,
    lo: npt.ArrayLike | None = None,
    hi: npt.ArrayLike | None = None,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """:class:`SeverityFilter` over a whole series of valid estimates, ``t_s`` (N,) and (N, R)
    arrays (``lo``/``hi`` default to ``severity``): the daemon's published values, for offline
    evaluation. Use one call per flight."""
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    sev = np.asarray(severity, dtype=np.float64)
    lo_a = sev if lo is None else np.asarray(lo, dtype=np.float64)
    hi_a = sev if hi is None else np.asarray(hi, dtype=np.float64)
    if (
        sev.ndim != 2
        or sev.shape[0] != t.shape[0]
        or lo_a.shape != sev.shape
        or hi_a.shape != sev.shape
    ):
        raise ValueError(f"severity, lo, hi must be (N, R) with N = {t.shape[0]}")
    filt = SeverityFilter(smooth_s)
    out = np.empty((3,) + sev.shape, dtype=np.float32)
    for i in range(t.shape[0]):
        out[0, i], out[1, i], out[2, i] = filt.update(float(t[i]), sev[i], lo_a[i], hi_a[i])
    return out[0], out[1], out[2]


def most_damaged_rotor(severity: npt.ArrayLike, states: tuple[RotorState, ...]) -> int:
    """The 1-based rotor with the highest severity among those not HEALTHY; 0 for none."""
    sev = np.asarray(severity, dtype=np.float64).reshape(-1)
    best, best_sev = 0, -math.inf
    for r, st in enumerate(states):
        if st is not RotorState.HEALTHY and sev[r] > best_sev:
            best, best_sev = r + 1, float(sev[r])
    return best


@dataclass(frozen=True)
class AlertSeries:
    """:func:`run_alert_rule`'s result over a whole time series."""

    t_s: npt.NDArray[np.float64]  # (N,)
    rotor_states: npt.NDArray[np.int8]  # (N, R) RotorState values
    monitor_states: npt.NDArray[np.int8]  # (N,) MonitorState values
    transitions: tuple[Transition, ...]

    @property
    def alerts(self) -> tuple[Transition, ...]:
        """Only the rises (HEALTHY -> SUSPECT / FAULT, SUSPECT -> FAULT)."""
        return tuple(tr for tr in self.transitions if tr.is_alert)

    def first_alert_s(self, rotor: int) -> float | None:
        """Time of the first alert naming ``rotor`` (1-based), or None."""
        for tr in self.transitions:
            if tr.is_alert and tr.rotor == rotor:
                return tr.t_s
        return None


def run_alert_rule(
    cfg: DecisionConfig,
    t_s: npt.ArrayLike,
    severity: npt.ArrayLike,
    valid: npt.ArrayLike | None = None,
    switches: Sequence[tuple[int, DecisionConfig]] = (),
) -> AlertSeries:
    """The daemon's rule over a whole series: ``t_s`` (N,), ``severity`` (N, R), ``valid`` (N,).

    Pure: a fresh :class:`AlertRule` per call. Use one call per flight (or per segment): time
    going backwards restarts the dwell timers but keeps states, as in the daemon. ``switches``:
    (index, config) where another model's levels take over from that state on, as the daemon's
    rule is reconfigured when another model judges (states kept, dwell timers restarted).
    """
    at = dict(switches)
    t = np.asarray(t_s, dtype=np.float64).reshape(-1)
    sev = np.asarray(severity, dtype=np.float64)
    if sev.ndim != 2 or sev.shape[0] != t.shape[0]:
        raise ValueError(f"severity must be (N, R) with N = {t.shape[0]}, got {sev.shape}")
    ok = np.ones(t.shape[0], dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    if ok.shape != t.shape:
        raise ValueError(f"valid must be ({t.shape[0]},), got {ok.shape}")
    rule = AlertRule(cfg, sev.shape[1])
    states = np.zeros(sev.shape, dtype=np.int8)
    monitor = np.zeros(t.shape[0], dtype=np.int8)
    transitions: list[Transition] = []
    for i in range(t.shape[0]):
        if i in at and at[i] != rule.cfg:
            rule.reconfigure(at[i])
        d = rule.update(float(t[i]), sev[i], bool(ok[i]))
        states[i] = [s.value for s in d.rotor_states]
        monitor[i] = d.monitor_state.value
        transitions.extend(d.transitions)
    return AlertSeries(t, states, monitor, tuple(transitions))
