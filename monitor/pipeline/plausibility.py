"""Plausibility of the inputs, channel by channel: the reason a state may not be judged.

The pipeline checks that inputs arrive (``stale_streams``) and are finite; it cannot tell a hung
ESC telemetry (the same rpm, record after record), an ESC that reads 0 rpm while its motor turns,
a wrong pole count (every rpm x4 or x0.5) or a motor output outside the autopilot's range from a
healthy flight. ``InputCheck`` looks at every sample the state uses and keeps, per channel, the
intervals of log time in which that channel is implausible, each with its reason:

- **frozen**: a rotor channel or the body rates unchanged (within ``quantum``) for longer than
  ``frozen_rotor_s`` / ``frozen_rates_s`` while flying. The bounds lie above the longest runs of
  unchanged values in the healthy flights of the real logs (``docs/reliability.md``, measured by
  ``tests/reliability/figures.py``); a motor output pinned at MOT_PWM_MIN, MOT_PWM_MAX or
  the spin minimum is saturated, not frozen;
- **stopped**: ESC rpm below ``stopped_rpm`` for ``stopped_s`` while the other rotors spin (an
  ESC telemetry fault, or a stopped motor: neither can be judged by a model of turning rotors);
- **out of range**: a motor output outside MOT_PWM_MIN..MOT_PWM_MAX (``pwm_margin_us``); an rpm
  above ``kv_rpm_per_v`` x battery voltage where the KV is given, or above ``rpm_max``; the mean
  rotor channel in flight outside the model's training range (its normalisation offset
  +- ``domain_z`` scales, held ``domain_s``: a wrong pole count reads x4 or x0.5 of hover);
- **not finite**: a NaN or infinite value in a field the state reads;
- **noisier than the model's training flights**: a window whose rotor channel steps by more
  than ``noise_margin`` times the most of the model's training windows (``monitor.model.noise``,
  judged on the window by the engine, and every window of the flight once its windows have
  been above it for ``noise_s``; a model whose card does not record it has no such check); and a
  flight whose body rates step by more than ``noise_margin`` times the noisiest of the model's
  training flights (the median over the flight's windows, once they span ``noise_s``): the rest
  of that flight, which the daemon hands to its models for noisy vehicles where it has them;
- **time going backwards** within a stream, and events the caller reports (``note``: a vehicle
  reboot).

An interval starts at the sample that shows the fault and ends ``hold_s`` (one window span by
default) after the channel is plausible again, so no window holding a bad value is judged.
``reason_at(t)`` uses only intervals begun at or before ``t``: the answer at ``t`` depends on the
samples up to ``t`` only, so the streaming path (samples one by one) and the batch path
(``Engine.check_log``: the streaming path's samples, before the windows) give the same reason
for every state.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from dataclasses import fields as dataclass_fields

from monitor.logs.logdata import Sample
from monitor.pipeline.resample import ATTITUDE_FIELDS, EKF_FIELDS, RATES_FIELDS, channel_unit
from monitor.validate import flag, number

__all__ = ["InputCheck", "PlausibilityConfig"]

ARMED = "armed"
KEEP_S = 120.0  # streaming: intervals ended this long before the newest sample are forgotten
MAX_INTERVALS = 4096  # per check, whatever the input does


@dataclass(frozen=True)
class PlausibilityConfig:
    """Bounds of the input checks (see the module docstring); errors name the field."""

    enabled: bool = True
    frozen_rotor_s: float = 5.0  # real logs: longest unchanged motor output in flight 3.1 s
    frozen_rates_s: float = 1.0  # real logs: no body rate repeats exactly in flight
    quantum_rpm: float = 0.5  # rpm within this of a run's first value count as unchanged
    quantum_pwm_us: float = 0.5
    quantum_rad_s: float = 0.0
    stopped_rpm: float = 500.0
    stopped_s: float = 0.5
    pwm_margin_us: float = 25.0
    rpm_max: float = 60_000.0
    kv_rpm_per_v: float = 0.0  # motor KV (rpm per volt); 0: unknown, rpm_max bounds the rpm
    kv_margin: float = 1.1  # rpm may exceed KV x voltage by this factor (no-load rpm)
    domain_z: float = 5.0
    domain_s: float = 1.0
    hold_s: float = 0.0  # how long a fault holds after it ends; 0: one window span
    # a window whose rotor-channel noise is above this many times the largest of the model's
    # training windows, or a flight whose body-rate noise is above this many times its noisiest
    # training flight's, is out of the model's domain (monitor.model.noise); 0: no such check
    noise_margin: float = 2.0
    noise_s: float = 10.0  # windows above it for this long in a flight: the rest of it too

    def __post_init__(self) -> None:
        flag(self, "plausibility", "enabled")
        numbers = [f.name for f in dataclass_fields(self) if f.name != "enabled"]
        number(self, "plausibility", *numbers, lo=0.0)


@dataclass
class _Interval:
    t_on: float
    t_off: float  # math.inf while the fault lasts
    reason: str


@dataclass
class _Run:
    """A run of unchanged values: its first time and value."""

    t0: float = math.nan
    ref: float = math.nan


class InputCheck:
    """Samples in; ``reason_at(t)``: "" where every input is plausible at ``t``, else why not.

    ``rotor_sources`` (stream, field) per rotor in motor order; ``norm`` the model's (offset,
    scale) of the rotor channel, for the domain check (None: no domain check); ``params`` the
    vehicle's MOT_PWM_MIN / MOT_PWM_MAX / MOT_SPIN_MIN; ``keep_all`` keeps every interval (batch).
    """

    def __init__(
        self,
        rotor_sources: Sequence[tuple[str, str]],
        channel: str,
        cfg: PlausibilityConfig | None = None,
        *,
        params: Mapping[str, float] | None = None,
        norm: tuple[float, float] | None = None,
        window_s: float = 10.0,
        max_gap_s: float = 1.0,
        spin: float | None = None,
        armed_at_start: bool = False,
        keep_all: bool = False,
    ) -> None:
        self.cfg = cfg or PlausibilityConfig()
        self.channel = channel
        self.sources = tuple(rotor_sources)
        self._by_stream: dict[str, list[tuple[int, str]]] = {}  # stream -> (rotor, field)
        for k, (stream, name) in enumerate(self.sources):
            self._by_stream.setdefault(stream, []).append((k, name))
        self.norm = norm
        self.hold_s = self.cfg.hold_s or window_s
        self.max_gap_s = max_gap_s
        self.spin = spin if spin is not None else (2000.0 if channel == "rpm" else 1250.0)
        self.keep_all = keep_all
        p = params or {}
        self.pwm_min = _positive(p.get("MOT_PWM_MIN"), 1000.0)
        self.pwm_max = _positive(p.get("MOT_PWM_MAX"), 2000.0)
        spin_min = float(p.get("MOT_SPIN_MIN", 0.15) or 0.0)
        self.pwm_spin_min = self.pwm_min + spin_min * (self.pwm_max - self.pwm_min)
        self.armed = armed_at_start
        n = len(self.sources)
        self.latest: list[tuple[float, float]] = [(-math.inf, math.nan)] * n  # (t, value) per rotor
        self._runs = [_Run() for _ in range(n)]
        self._rate_run = _Run()
        self._stopped_since: list[float | None] = [None] * n
        self._domain_since: float | None = None
        self._voltage_v = math.nan
        self._last_t: dict[str, float] = {}
        self._open: dict[str, _Interval] = {}  # key -> the interval of a fault now
        self._closed: dict[str, deque[_Interval]] = {}
        self._now = -math.inf
        self.counts: dict[str, int] = {}  # key -> intervals begun

    # -- input ---------------------------------------------------------------------------
    def push(self, s: Sample) -> None:
        t = float(s.t_s)
        if not math.isfinite(t):
            return
        self._now = max(self._now, t)
        if s.stream == ARMED:
            self.armed = float(s.values.get("armed", 0.0)) > 0.5
            return
        if s.stream == "battery":
            v = s.values.get("voltage_v", math.nan)
            self._voltage_v = float(v) if v is not None else math.nan
            return
        fields = _STREAM_FIELDS.get(s.stream)
        rotors = self._by_stream.get(s.stream)
        if fields is None and rotors is None:
            return
        last = self._last_t.get(s.stream)
        if last is not None and t < last:
            self._pulse(
                f"time:{s.stream}",
                t,
                f"{s.stream} time went backwards ({t:.3f} s after {last:.3f} s)",
            )
            return
        self._last_t[s.stream] = t
        if fields is not None:
            self._check_finite(s, fields, s.stream, t)
            if s.stream == "rates":
                self._check_rates(s, t)
        for k, f in rotors or ():
            self._rotor(k, f, s, t)

    def note(self, t_s: float, key: str, reason: str) -> None:
        """An event the caller sees (a vehicle reboot, another system id): ``hold_s`` of UNKNOWN."""
        self._pulse(key, t_s, reason)

    # -- output --------------------------------------------------------------------------
    def reason_at(self, t_s: float) -> str:
        """Why the inputs at ``t_s`` (and the window before it) are implausible; "" if they are not."""
        if not self.cfg.enabled:
            return ""
        why = []
        for key in sorted(set(self._open) | set(self._closed)):
            iv = self._open.get(key)
            if iv is not None and iv.t_on <= t_s:
                why.append(iv.reason)
                continue
            for old in reversed(self._closed.get(key, ())):
                if old.t_on <= t_s < old.t_off + self.hold_s:
                    why.append(old.reason)
                    break
        return "implausible input: " + "; ".join(why) if why else ""

    # -- checks --------------------------------------------------------------------------
    def _flying(self) -> bool:
        if not self.armed:
            return False
        vals = [v for t, v in self.latest if self._now - t <= self.max_gap_s and math.isfinite(v)]
        return bool(vals) and sum(vals) / len(vals) > self.spin

    def _check_finite(self, s: Sample, fields: tuple[str, ...], name: str, t: float) -> None:
        bad = [f for f in fields if f in s.values and not _finite(s.values[f])]
        self._set(f"nan:{name}", t, bool(bad), lambda: f"{name} {','.join(bad)} not finite")

    def _check_rates(self, s: Sample, t: float) -> None:
        vals = [s.values.get(f, math.nan) for f in RATES_FIELDS]
        if not all(_finite(v) for v in vals):
            return
        key = sum(abs(float(v)) * w for v, w in zip(vals, (1.0, 7.0, 13.0), strict=True))
        frozen = self._frozen(
            self._rate_run, t, key, self.cfg.quantum_rad_s, self.cfg.frozen_rates_s
        )
        self._set(
            "frozen:rates",
            t,
            frozen,
            lambda: f"body rates unchanged for more than {self.cfg.frozen_rates_s:g} s",
        )

    def _rotor(self, k: int, field: str, s: Sample, t: float) -> None:
        raw = s.values.get(field)
        name = f"rotor {k + 1} {'ESC rpm' if self.channel == 'rpm' else 'motor output'}"
        if raw is None or not _finite(raw):
            self._set(f"nan:rotor{k + 1}", t, raw is not None, lambda: f"{name} not finite")
            return
        self._set(f"nan:rotor{k + 1}", t, False, lambda: "")
        v = float(raw)
        self.latest[k] = (t, v)
        flying = self._flying()
        cfg = self.cfg
        if self.channel == "rpm":
            self._rpm_checks(k, name, v, t, flying)
            q, bound = cfg.quantum_rpm, cfg.frozen_rotor_s
        else:
            lo, hi = self.pwm_min - cfg.pwm_margin_us, self.pwm_max + cfg.pwm_margin_us
            out = self.armed and not lo <= v <= hi
            self._set(
                f"range:rotor{k + 1}",
                t,
                out,
                lambda: (
                    f"{name} {v:.0f} us outside MOT_PWM_MIN..MAX ({self.pwm_min:.0f}-{self.pwm_max:.0f} us)"
                ),
            )
            q, bound = cfg.quantum_pwm_us, cfg.frozen_rotor_s
        if self.channel == "pwm":  # pinned at a limit: saturated, not frozen
            saturated = v <= self.pwm_min + 1 or v >= self.pwm_max - 1
            saturated = saturated or abs(v - self.pwm_spin_min) <= 1
        else:  # a stopped rotor: the stopped check names it
            saturated = v < cfg.stopped_rpm
        run = self._runs[k]
        frozen = flying and not saturated and self._frozen(run, t, v, q, bound)
        if not flying or saturated:
            run.t0 = math.nan
        self._set(
            f"frozen:rotor{k + 1}",
            t,
            frozen,
            lambda: f"{name} unchanged at {run.ref:.0f} for more than {bound:g} s",
        )
        self._domain(t, flying)

    def _rpm_checks(self, k: int, name: str, v: float, t: float, flying: bool) -> None:
        cfg = self.cfg
        top, why = cfg.rpm_max, f"rpm_max {cfg.rpm_max:.0f}"
        if cfg.kv_rpm_per_v > 0 and math.isfinite(self._voltage_v) and self._voltage_v > 0:
            top = cfg.kv_rpm_per_v * self._voltage_v * cfg.kv_margin
            why = f"KV {cfg.kv_rpm_per_v:g} x {self._voltage_v:.1f} V"
        self._set(f"range:rotor{k + 1}", t, v > top or v < 0, lambda: f"{name} {v:.0f} above {why}")
        others = [
            ov
            for j, (ot, ov) in enumerate(self.latest)
            if j != k and t - ot <= self.max_gap_s and math.isfinite(ov)
        ]
        spinning = self.armed and bool(others) and sum(others) / len(others) > self.spin
        low = spinning and v < cfg.stopped_rpm
        since = self._stopped_since[k]
        if low and since is None:
            self._stopped_since[k] = since = t
        elif not low:
            self._stopped_since[k] = since = None
        stopped = since is not None and t - since >= cfg.stopped_s
        self._set(
            f"stopped:rotor{k + 1}",
            t,
            stopped,
            lambda: (
                f"{name} {v:.0f} while the other rotors spin (ESC telemetry lost or motor stopped)"
            ),
        )

    def _domain(self, t: float, flying: bool) -> None:
        if self.norm is None:
            return
        offset, scale = self.norm
        vals = [v for ot, v in self.latest if t - ot <= self.max_gap_s and math.isfinite(v)]
        if len(vals) < len(self.latest) or scale <= 0:
            return
        mean = sum(vals) / len(vals)
        z = (mean - offset) / scale
        out = flying and abs(z) > self.cfg.domain_z
        if out and self._domain_since is None:
            self._domain_since = t
        elif not out:
            self._domain_since = None
        held = self._domain_since is not None and t - self._domain_since >= self.cfg.domain_s
        unit = channel_unit(self.channel)
        self._set(
            "domain:rotors",
            t,
            held,
            lambda: (
                f"mean rotor channel {mean:.0f} {unit} outside the model's range ({offset:.0f} +- {self.cfg.domain_z:g} x {scale:.0f}): wrong ESC pole count or scaling?"
            ),
        )

    @staticmethod
    def _frozen(run: _Run, t: float, v: float, q: float, bound_s: float) -> bool:
        if math.isnan(run.t0) or abs(v - run.ref) > q:
            run.t0, run.ref = t, v
            return False
        return t - run.t0 > bound_s

    # -- intervals -----------------------------------------------------------------------
    def _set(self, key: str, t: float, bad: bool, reason: Callable[[], str]) -> None:
        """The fault ``key`` begins (``bad``) or ends at ``t``; ``reason`` made only when it begins."""
        iv = self._open.get(key)
        if bad and iv is None:
            self._open[key] = _Interval(t, math.inf, reason())
            self.counts[key] = self.counts.get(key, 0) + 1
        elif not bad and iv is not None:
            iv.t_off = t
            del self._open[key]
            self._close(key, iv)

    def _pulse(self, key: str, t: float, reason: str) -> None:
        self.counts[key] = self.counts.get(key, 0) + 1
        self._close(key, _Interval(t, t, reason))

    def _close(self, key: str, iv: _Interval) -> None:
        q = self._closed.setdefault(key, deque(maxlen=None if self.keep_all else MAX_INTERVALS))
        if q and iv.t_on <= q[-1].t_off + self.hold_s:  # overlapping holds: one interval
            q[-1].t_off = max(q[-1].t_off, iv.t_off)
        else:
            q.append(iv)
        if not self.keep_all:
            while q and q[0].t_off + self.hold_s < self._now - KEEP_S:
                q.popleft()


_STREAM_FIELDS: dict[str, tuple[str, ...]] = {
    "attitude": ATTITUDE_FIELDS,
    "rates": RATES_FIELDS,
    "ekf": EKF_FIELDS,
}


def _finite(v: object) -> bool:
    try:
        return math.isfinite(float(v))  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False


def _positive(value: float | None, default: float) -> float:
    v = float(value or 0.0)
    return v if math.isfinite(v) and v > 0 else default
