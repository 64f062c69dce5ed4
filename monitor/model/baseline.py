"""In-flight baseline: the flight's own healthy rotor shares, learned in the air, as a calibration.

Why: a motor-output (PWM) model sees the mixer's outputs, which carry four numbers per state (roll,
pitch, yaw and throttle demand), so a blade-tip loss on one rotor and a few millimetres of CG shift
ask the same roll and pitch trim of it. On one airframe the CG moves from flight to flight (battery
and payload placement), and a model that has to guess it splits a 1-5 % damage between the rotors
of one spin direction (``docs/evaluation.md``, protocol (a)). A fault that starts in flight (a
blade strike) comes after a stretch of healthy flight whose shares hold this flight's trim: learnt
there, they are this flight's calibration (``monitor.model.calibrate``), and the roll and pitch that
change after it are the damage's.

The rule (``InFlightBaseline.observe``, fed every evaluated window in time order, by the engine of
the daemon and replay and by ``training.evaluate``, the same code):

* *learning*: each window's new states that are steady (``monitor.model.calibrate.steady_mask`` with
  ``IN_FLIGHT_LIMITS``) are kept; with ``steady_states`` of them, their median log share is the flight's baseline (*ready*)
  and the windows after it are judged calibrated by it, by the model for after the baseline
  where there is one (a network trained on flights so calibrated, ``calibrate_flights`` in
  ``training.train``; ``models/hexa-x-pwm-inflight.onnx``), else by the same model.
* the take-off check: while it learns, the estimate published for a window must stay below a
  limit on every rotor. With a *reference* (the vehicle's airframe calibration, or the median
  baseline of its earlier flights kept on disk by ``BaselineStore``, ``in_flight_baseline.store``)
  the published estimate is calibrated by it and the limit is ``max_severity``: a healthy vehicle
  reads near 0 there, and a damage present at take-off reads as itself. Without a reference the
  estimate is uncalibrated and reads the vehicle's own healthy spread (a real quad's 30-60 us
  between motors reads several percent), so the limit is ``unreferenced_max_severity``: a healthy
  vehicle always learns its baseline, and only a damage above that limit at take-off is caught.
* when the estimate reads the limit or more while learning, a fault came first: the steady states
  learnt more than ``partial_margin_s`` before that are the baseline if there are
  ``partial_min_states`` of them (the flight was healthy then); else (a vehicle that took off
  damaged) the flight is *abandoned* and judged without a flight baseline (with its reference
  where there is one), as it would be with the option off.
* an invalid update saying "no state" (disarmed, rotors stopped, a gap in the log) ends the
  flight: the next one learns afresh (a new battery moves the CG). Stale inputs in flight keep it.
  A learnt baseline is added to the store, where there is one, so the vehicle's next flight has
  a reference even without a calibration file.

Failure modes, by construction: (1) without a reference, a damage present at take-off and below
``unreferenced_max_severity`` is absorbed into the flight's baseline (it reads low by that much
for the whole flight), and the vehicle's first flights with such a damage put it into the store;
the median of ``BaselineStore.keep`` flights outvotes it only once most of them are healthy.
(2) With a reference, a vehicle whose healthy trim moved since (a new battery position, a new
propeller) may read up to ``max_severity`` at take-off and have its flight judged without a
baseline (``partial_min_states`` keeps the states before); its calibration should then be made
again. (3) A damage that grows slowly from take-off on is learnt as healthy in both cases.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml

from monitor.decision import SeverityFilter
from monitor.model.calibrate import (
    Calibration,
    SteadyLimits,
    effort_log_share,
    steady_mask,
)
from monitor.model.infer import Model
from monitor.pipeline.timeline import DEFAULT_PWM_MIN_US
from monitor.validate import flag, integer, number, string

log = logging.getLogger(__name__)

LEARNING, READY, ABANDONED = "learning", "ready", "abandoned"
# Steady enough to learn from: looser than a calibration flight's (``SteadyLimits()``), since a
# flight may hover for a few seconds only; chosen on the validation flights with the step count
# (``docs/evaluation.md``: 3 s of these, 96.0 % all rotors, against 94.2 % for 5 s of the
# calibration's limits)
IN_FLIGHT_LIMITS = SteadyLimits(max_rate_radps=0.3, max_tilt_rad=0.2, max_climb_mps=0.6)


@dataclass(frozen=True)
class BaselineConfig:
    """The ``in_flight_baseline`` section of the daemon's config (and ``fdi-train evaluate``)."""

    enabled: bool = False  # on for every vehicle
    motor_outputs: bool = True  # on for a vehicle judged from its motor outputs (no ESC RPM)
    steady_states: int = 30  # steady states to learn from (3 s at 10 Hz)
    max_severity: float = 0.03  # with a reference: the calibrated estimate stays below this
    # without one: the uncalibrated estimate (the vehicle's own healthy spread) stays below this;
    # the critical level: a healthy vehicle never reaches it, a take-off damage above it trips
    unreferenced_max_severity: float = 0.15
    store: str = ""  # file of the vehicle's earlier flights' baselines ("": none)
    # when it does not: at least this many steady states learnt more than partial_margin_s before
    # are the baseline (0: the flight is judged without one); chosen on data/valc
    partial_min_states: int = 20
    partial_margin_s: float = 3.0

    def active(self, rotor_channel: str) -> bool:
        """Whether a vehicle whose rotors are read from ``rotor_channel`` learns one."""
        return self.enabled or (self.motor_outputs and rotor_channel == "pwm")

    def for_after_model(self, after: Model | None) -> BaselineConfig:
        """This config with the steady-state count the model for after the baseline was trained
        with (its card's ``baseline_steady_states``), where it names one: a baseline learnt from
        fewer states than the training flights' carries more of the flight's slow wander."""
        n = after.meta.baseline_steady_states if after is not None else None
        return self if n is None or n == self.steady_states else replace(self, steady_states=n)

    def __post_init__(self) -> None:
        section = "in_flight_baseline"
        flag(self, section, "enabled", "motor_outputs")
        integer(self, section, "steady_states", lo=10, hi=100_000)
        number(
            self, section, "max_severity", "unreferenced_max_severity", lo=0.0, hi=1.0, lo_open=True
        )
        string(self, section, "store")
        integer(self, section, "partial_min_states", lo=0, hi=100_000)
        number(self, section, "partial_margin_s", lo=0.0, hi=600.0)


class InFlightBaseline:
    """One vehicle's flight baseline, learnt from the windows it is shown (module docstring).

    ``rotor_index``: the window columns of rotor 1..R in the order the model reads them (the
    calibration it returns is in that order); ``rate_hz``: the window's state rate, which dates
    each row from the window's end, so that a state shown in two windows counts once."""

    def __init__(
        self,
        cfg: BaselineConfig,
        frame: str,
        rotor_channel: str,
        feature_names: Sequence[str],
        rotor_index: Sequence[int],
        rate_hz: float,
        pwm_min_us: float = DEFAULT_PWM_MIN_US,
        limits: SteadyLimits = IN_FLIGHT_LIMITS,
    ) -> None:
        self.cfg = cfg
        self.frame, self.rotor_channel = frame, rotor_channel
        self.feature_names = tuple(feature_names)
        self.rotor_index = np.asarray(rotor_index, dtype=np.intp)
        self.period_s = 1.0 / rate_hz
        self.pwm_min_us = pwm_min_us
        self.limits = limits
        self.referenced = False  # the published estimate is calibrated by a reference
        self.flights = 0  # flights whose baseline was learnt
        self.abandoned_flights = 0
        self.reset()

    def reset(self) -> None:
        """A new flight: learn afresh."""
        self.state = LEARNING
        self.calibration: Calibration | None = None
        self.ready_t_s: float | None = None
        self._last_t = -math.inf
        self._rows: list[npt.NDArray[np.float64]] = []  # learnt steady states' rotor channels
        self._times: list[npt.NDArray[np.float64]] = []  # and their times
        self._n = 0

    @property
    def learnt(self) -> int:
        return self._n

    @property
    def limit(self) -> float:
        """The take-off check's limit: ``max_severity`` with a reference, else
        ``unreferenced_max_severity``."""
        cfg = self.cfg
        return cfg.max_severity if self.referenced else cfg.unreferenced_max_severity

    def observe(
        self, t_end_s: float, window: npt.NDArray[np.floating], published: npt.ArrayLike | None
    ) -> Calibration | None:
        """One evaluated window (T, F) ending at ``t_end_s`` and the estimate published for it
        without a flight baseline (R,); the flight's calibration when this window completes it,
        else ``None``."""
        if self.state != LEARNING:
            return None
        if published is not None and float(np.max(published)) >= self.limit:
            return self._tripped(t_end_s, float(np.max(published)))
        t_len = window.shape[0]
        ages = np.arange(t_len - 1, -1, -1, dtype=np.float64) * self.period_s
        t_rows = t_end_s - ages
        new = t_rows > self._last_t + 0.5 * self.period_s
        self._last_t = max(self._last_t, t_end_s)
        rows = np.asarray(window[new], dtype=np.float64)
        t_rows = t_rows[new]
        keep = steady_mask(rows, self.feature_names, self.limits)
        rotor = rows[keep][:, self.rotor_index]
        t_rows = t_rows[keep]
        finite = np.all(np.isfinite(rotor), axis=1)
        rotor, t_rows = rotor[finite], t_rows[finite]
        if rotor.shape[0]:
            self._rows.append(rotor)
            self._times.append(t_rows)
            self._n += rotor.shape[0]
        if self._n < self.cfg.steady_states:
            return None
        return self._learn(np.concatenate(self._rows)[: self.cfg.steady_states], t_end_s)

    def _tripped(self, t_end_s: float, reading: float) -> Calibration | None:
        """The estimate read ``max_severity`` or more while learning: the states learnt more than
        ``partial_margin_s`` before, when at least ``partial_min_states``, are the baseline (the
        flight was healthy then); else the flight is judged without one."""
        cfg = self.cfg
        if cfg.partial_min_states and self._rows:
            t_rows = np.concatenate(self._times)
            old = t_rows < t_end_s - cfg.partial_margin_s
            if int(old.sum()) >= cfg.partial_min_states:
                log.warning(
                    "in-flight baseline: the estimate reads %.1f %% at t = %.1f s, before %d "
                    "steady states were learnt; the %d learnt before t = %.1f s are the baseline",
                    100 * reading,
                    t_end_s,
                    cfg.steady_states,
                    int(old.sum()),
                    t_end_s - cfg.partial_margin_s,
                )
                return self._learn(np.concatenate(self._rows)[old], t_end_s)
        self.state = ABANDONED
        self.abandoned_flights += 1
        log.warning(
            "in-flight baseline abandoned at t = %.1f s: the estimate reads %.1f %% (limit "
            "%.1f %%) before %d of %d steady states were learnt; this flight is judged without "
            "it",
            t_end_s,
            100 * reading,
            100 * self.limit,
            self._n,
            cfg.steady_states,
        )
        return None

    def _learn(self, rotor: npt.NDArray[np.float64], t_end_s: float) -> Calibration:
        effort = rotor - self.pwm_min_us if self.rotor_channel == "pwm" else rotor
        share = effort_log_share(effort)
        share -= share.mean()
        self.calibration = Calibration(
            frame=self.frame,
            rotor_channel=self.rotor_channel,
            share=tuple(float(v) for v in np.exp(share)),
            pwm_min_us=self.pwm_min_us,
            n_flights=1,
            n_states=int(rotor.shape[0]),
            sources=("in-flight baseline",),
        )
        self.state, self.ready_t_s, self._rows, self._times = READY, t_end_s, [], []
        self.flights += 1
        log.info(
            "in-flight baseline learnt at t = %.1f s from %d steady states: shares %s",
            t_end_s,
            rotor.shape[0],
            " ".join(f"{v:.4f}" for v in self.calibration.share),
        )
        return self.calibration


def flight_published(
    model: Model,
    x: npt.NDArray[np.float32],
    t_end_s: npt.ArrayLike,
    smooth_s: float,
    calibration: Calibration | None,
    baseline: InFlightBaseline,
    after: Model | None = None,
    breaks: npt.ArrayLike | None = None,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
    """The published (severity, lo, hi), each (N, R), of one flight's windows ``x`` (N, T, F),
    rotors in the model's order, ending at ``t_end_s`` (N,): the engine's rule (``Engine.flush``)
    over a whole flight, for offline evaluation. ``calibration``: the vehicle's, used until the
    flight's own baseline is learnt; ``after``: the model for the windows after that (else
    ``model``; ``calibration`` is the take-off check's reference). ``baseline`` is reset first.
    ``breaks`` (N,): True before a window that follows states the engine did not judge (it
    resets the average there, and the baseline goes on)."""
    t = np.asarray(t_end_s, dtype=np.float64).reshape(-1)
    cut = np.zeros(t.shape[0], bool) if breaks is None else np.asarray(breaks, dtype=bool)
    baseline.reset()
    baseline.referenced = calibration is not None
    pr = model.predict(x, calibration=calibration)
    sev, lo, hi = (np.array(a, dtype=np.float32) for a in (pr.severity, pr.lo, pr.hi))
    filt = SeverityFilter(smooth_s)
    out = np.empty((3,) + sev.shape, dtype=np.float32)
    for i in range(t.shape[0]):
        if cut[i]:
            filt.reset()
        out[0, i], out[1, i], out[2, i] = filt.update(float(t[i]), sev[i], lo[i], hi[i])
        cal = baseline.observe(float(t[i]), x[i], out[0, i])
        if cal is not None and i + 1 < t.shape[0]:
            rest = (after or model).predict(x[i + 1 :], calibration=cal)
            sev[i + 1 :], lo[i + 1 :], hi[i + 1 :] = rest.severity, rest.lo, rest.hi
    return out[0], out[1], out[2]


class BaselineStore:
    """The baselines of one vehicle's earlier flights, kept in a YAML file (``in_flight_baseline.store``):
    their median is the vehicle's reference when it has no airframe calibration. ``keep``: the
    newest flights kept. A missing file is an empty store; an unreadable one is logged and
    treated as empty (never a crash), and written afresh by the next learnt baseline."""

    keep = 10

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def _read(self) -> list[dict[str, Any]]:
        if not self.path.is_file():
            return []
        try:
            data = yaml.safe_load(self.path.read_text())
            flights = data["flights"] if isinstance(data, dict) else None
            if not isinstance(flights, list):
                raise ValueError("no 'flights' list")
            return [f for f in flights if isinstance(f, dict)]
        except (OSError, ValueError, KeyError, yaml.YAMLError) as exc:
            log.warning("baseline store %s unreadable (%s): treated as empty", self.path, exc)
            return []

    def reference(self, frame: str, rotor_channel: str) -> Calibration | None:
        """The median of the stored baselines of this frame and rotor channel; ``None`` if none."""
        rows: list[list[float]] = []
        pwm_min = DEFAULT_PWM_MIN_US
        for f in self._read():
            share = f.get("share")
            if f.get("frame") != frame or f.get("rotor_channel") != rotor_channel:
                continue
            if not isinstance(share, list) or not all(isinstance(v, (int, float)) for v in share):
                continue
            if all(v > 0 and math.isfinite(v) for v in share):
                rows.append([float(v) for v in share])
                pwm_min = float(f.get("pwm_min_us", pwm_min))
        if not rows or len({len(r) for r in rows}) != 1:
            return None
        logs = np.median(np.log(np.asarray(rows)), axis=0)
        logs -= logs.mean()
        return Calibration(
            frame=frame,
            rotor_channel=rotor_channel,
            share=tuple(float(v) for v in np.exp(logs)),
            pwm_min_us=pwm_min,
            n_flights=len(rows),
            sources=(f"in-flight baselines of {len(rows)} earlier flights ({self.path.name})",),
        )

    def add(self, cal: Calibration, t_s: float) -> None:
        """Keep one flight's learnt baseline (the newest ``keep``)."""
        flights = self._read()
        flights.append(
            {
                "frame": cal.frame,
                "rotor_channel": cal.rotor_channel,
                "share": [round(v, 6) for v in cal.share],
                "pwm_min_us": cal.pwm_min_us,
                "learnt_at_s": round(t_s, 2),
            }
        )
        text = yaml.safe_dump({"flights": flights[-self.keep :]}, sort_keys=False)
        tmp = self.path.with_suffix(self.path.suffix + ".tmp")
        try:
            tmp.write_text(text)
            tmp.replace(self.path)
        except OSError as exc:
            log.warning("baseline store %s not written: %s", self.path, exc)
