"""The rotor-channel noise of a window, against the noise of the model's training flights.

A network judges a vehicle like the ones it was trained on. A model trained on quiet vehicles
(the simulator without its realism effects: motor outputs that step by 1-2 us from one 10 Hz
state to the next) reads the noise of a real vehicle (10-40 us: vibration through the rate loop,
the airflow) as damage: on realistic simulated healthy flights the shipped hexa-X motor-output
pair raises 200 false alarms an hour (docs/realism.md). Such a vehicle is outside the model's
domain, and the monitor says so (UNKNOWN) rather than a wrong answer.

``step_noise``: per window, the median over rotors of the median absolute step, from one state
to the next, of each rotor channel's deviation from the rotors' mean (us for motor outputs, rpm
for ESC rpm). The mean is taken out because a climb, a descent or a gust moves every rotor
together, on quiet and noisy vehicles alike; the medians keep a manoeuvre's few large steps from
counting. What is measured is the steady jitter of the channel between rotors.

A model's card may carry ``rotor_noise`` (``training.noisedomain``): that statistic over every
window of its training flights, its largest value ``max`` included. ``NoiseGate`` refuses a
window whose noise is above ``margin`` times that (``plausibility.noise_margin``, 2 by default;
0 turns the gate off); a card without ``rotor_noise`` has no gate. Noise is a property of the
vehicle, not of one window: once a flight's windows have been above the limit for ``hold_s``
(``plausibility.noise_s``, 10 s: one window span), ``NoiseDomain`` keeps every later window of
the flight out too, until the engine ends the flight (disarmed, landed or a gap). Below that,
each window is judged or refused on its own. Both depend on the windows in their order only, so
the streaming and the batch paths agree on every state; ``domain_windows`` is the same rule over
a whole flight's windows at once (``fdi-train evaluate``).

The body rates tell a quiet vehicle from a real one too: vibration through the rate loop makes a
real vehicle's roll and pitch rates step by 2-5 deg/s from one 10 Hz state to the next, where the
simulator without its realism effects steps by 0.2-1.5 (``rate_noise``: the median over roll and
pitch rate of the median absolute step, per window). A card may carry ``rate_noise``
(``training.noisedomain``): ``flight_max``, the largest over its training flights of each
flight's median window value. A rate reading is a property of the vehicle, not of one window (a
manoeuvre steps the rates too, a damaged rotor shakes them): ``NoiseDomain`` takes the median
over the flight's windows so far, once they span ``hold_s``, and a flight whose median is above
``margin`` times ``flight_max`` (the same ``plausibility.noise_margin``, 2) is out of the domain
until it ends, as above. Before its windows span ``hold_s``, a window above that limit is
refused on its own (the flight's domain is not known yet). A flight out of the domain is what
the daemon hands to the models for noisy vehicles (``model.noisy_models_dir``,
``monitor.daemon.engine``), where it has them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from monitor.model.infer import ModelMeta
from monitor.model.stats import RunningMedian
from monitor.pipeline.resample import channel_unit

__all__ = [
    "NoiseDomain",
    "NoiseGate",
    "domain_windows",
    "rate_noise",
    "step_noise",
]


def step_noise(x: npt.ArrayLike, rotor_index: Sequence[int]) -> npt.NDArray[np.float64]:
    """Windows (B, T, F) or one window (T, F) -> the rotor-channel step noise per window (B,)."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1] < 2:
        raise ValueError(f"windows must be (B, T, F) with T >= 2, got {a.shape}")
    rotors = a[:, :, list(rotor_index)]
    rotors = rotors - rotors.mean(axis=2, keepdims=True)  # the collective taken out
    steps = np.abs(np.diff(rotors, axis=1))  # (B, T-1, R)
    return np.median(np.median(steps, axis=1), axis=1)


RATE_FEATURES = ("p", "q")  # roll and pitch rate (rad/s), where a vehicle's vibration shows
# how the reasons of a state out of the domain begin (what a STATUSTEXT shortens them by)
ROTOR_NOISE_REASON = "out of domain: rotor channel noise"
RATE_NOISE_REASON = "out of domain: body-rate noise"


def rate_noise(x: npt.ArrayLike, rate_index: Sequence[int]) -> npt.NDArray[np.float64]:
    """Windows (B, T, F) or one window (T, F) -> the body-rate step noise per window (B,), in
    deg/s: the median over the columns ``rate_index`` (roll and pitch rate, rad/s) of the median
    absolute step from one state to the next."""
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 2:
        a = a[None]
    if a.ndim != 3 or a.shape[1] < 2:
        raise ValueError(f"windows must be (B, T, F) with T >= 2, got {a.shape}")
    steps = np.abs(np.diff(a[:, :, list(rate_index)], axis=1))  # (B, T-1, 2)
    per_window: npt.NDArray[np.float64] = np.median(np.median(steps, axis=1), axis=1)
    return np.degrees(per_window)


@dataclass(frozen=True)
class RateGate:
    """A flight whose median body-rate noise is above ``limit`` (``margin`` x the noisiest
    training flight's, ``training_max``) is out of the domain."""

    limit: float
    training_max: float
    margin: float
    rate_index: tuple[int, ...]

    @classmethod
    def for_model(cls, meta: ModelMeta, margin: float) -> RateGate | None:
        """The rate gate of a model's card; None where the card has no ``rate_noise`` or the
        margin is 0 (off)."""
        peak = meta.rate_noise_max
        if peak is None or margin <= 0:
            return None
        names = list(meta.feature_names)
        if not all(f in names for f in RATE_FEATURES):
            return None
        return cls(margin * peak, peak, margin, tuple(names.index(f) for f in RATE_FEATURES))

    def reason(self, noise: float, flight: bool = True) -> str:
        """Why a flight of this median rate noise (``flight``), or a window of it before the
        flight's domain is known, is out of the domain ("" where it is not)."""
        if noise <= self.limit:
            return ""
        what = "the median of this flight's windows" if flight else "this window's"
        return (
            f"{RATE_NOISE_REASON} {noise:.2f} deg/s per state ({what}), above "
            f"{self.margin:g} x the {self.training_max:.2f} deg/s of the model's noisiest "
            "training flight (a noisier vehicle than it was trained on)"
        )


@dataclass(frozen=True)
class NoiseGate:
    """Refuses windows noisier than ``limit`` (``margin`` x the training flights' ``max``)."""

    limit: float  # inf: no rotor-channel limit (a card with rate_noise only)
    training_max: float
    margin: float
    unit: str
    rotor_index: tuple[int, ...]
    rates: RateGate | None = None

    @classmethod
    def for_model(cls, meta: ModelMeta, margin: float) -> NoiseGate | None:
        """The gate of a model's card; None where the card has neither ``rotor_noise`` nor
        ``rate_noise``, or the margin is 0 (off)."""
        peak = meta.noise_max
        rates = RateGate.for_model(meta, margin)
        unit = channel_unit(meta.rotor_channel)
        if margin <= 0:
            return None
        if peak is None:
            if rates is None:
                return None
            return cls(math.inf, math.nan, margin, unit, tuple(meta.rotor_index), rates)
        return cls(margin * peak, peak, margin, unit, tuple(meta.rotor_index), rates)

    def reason(self, window: npt.ArrayLike) -> str:
        """ "" where the window's rotor-channel noise is within the limit, else why it is not
        judged."""
        if math.isinf(self.limit):
            return ""
        noise = float(step_noise(window, self.rotor_index)[0])
        if noise <= self.limit:
            return ""
        return (
            f"{ROTOR_NOISE_REASON} {noise:.1f} {self.unit} per state, above "
            f"{self.margin:g} x the {self.training_max:.1f} {self.unit} of the model's training "
            "flights (a noisier vehicle than it was trained on)"
        )


class NoiseDomain:
    """A flight's windows through a ``NoiseGate``: refused one by one, and every one once the
    flight's refused windows span ``hold_s`` (``windows_held`` windows of ``period_s`` each)."""

    def __init__(self, gate: NoiseGate, hold_s: float, period_s: float) -> None:
        self.gate = gate
        self.windows_held = max(1, math.ceil(hold_s / period_s - 1e-9))
        self.hold_s = hold_s
        self.refused = 0  # windows above the limit this flight
        self.rates = RunningMedian()  # the rate noise of this flight's windows
        self.latched = ""  # the reason, once the flight is out of the domain

    def reason(self, window: npt.ArrayLike) -> str:
        """ "" where the window is judged, else why it is not."""
        if self.latched:
            return self.latched
        noisy = self.gate.reason(window)  # the rotor channels: counted on every window
        if noisy:
            self.refused += 1
        early = ""
        rates = self.gate.rates
        if rates is not None:
            noise = float(rate_noise(window, rates.rate_index)[0])
            self.rates.add(noise)
            if len(self.rates) >= self.windows_held:
                why = rates.reason(self.rates.median())
                if why:
                    self.latched = f"{why}: out of domain until the flight ends"
                    return self.latched
            else:  # the flight's domain is not known yet: a noisy window is not judged
                early = rates.reason(noise, flight=False)
        if noisy and self.refused >= self.windows_held:
            self.latched = (
                f"{noisy}; above it for {self.hold_s:g} s of this flight: out of domain until "
                "the flight ends"
            )
            return self.latched
        return early or noisy

    def reset(self) -> None:
        """The flight ended: the next one starts judged."""
        self.refused, self.rates, self.latched = 0, RunningMedian(), ""


def domain_windows(
    gate: NoiseGate,
    hold_s: float,
    period_s: float,
    x: npt.ArrayLike,
    segment: npt.ArrayLike | None = None,
) -> tuple[npt.NDArray[np.bool_], list[tuple[int, int]]]:
    """``NoiseDomain`` over one flight's windows (B, T, F) in their order, one every
    ``period_s``: True where the daemon refuses the window; and the spans [start, end) of the
    windows out of the domain for good, each from the window that latched its flight to the end
    of that flight's segment (where the daemon hands the flight to the models for noisy
    vehicles). ``segment`` (B,): the timeline segment of each window; a new one starts the domain
    afresh, as the daemon's does after a gap (the flight ended)."""
    above = step_noise(x, gate.rotor_index) > gate.limit
    rates = None if gate.rates is None else rate_noise(x, gate.rates.rate_index)
    held = NoiseDomain(gate, hold_s, period_s).windows_held
    seg = np.zeros(above.shape[0], np.int64) if segment is None else np.asarray(segment)
    if seg.shape != above.shape:
        raise ValueError(f"segment must be ({above.shape[0]},), got {seg.shape}")
    out = above.copy()
    spans: list[tuple[int, int]] = []
    starts = np.flatnonzero(np.r_[True, seg[1:] != seg[:-1]])
    for a, b in zip(starts, np.r_[starts[1:], above.shape[0]], strict=True):
        count = np.cumsum(above[a:b])
        latched = np.flatnonzero(count >= held)
        first = int(latched[0]) if latched.size else int(b - a)
        if rates is not None and gate.rates is not None:
            flight = rates[a:b]
            early = flight[: held - 1] > gate.rates.limit  # before the flight's domain is known
            out[a : a + early.size] |= early
            first = min(first, _rates_latch(flight, held, gate.rates.limit))
        out[a + first : b] = True
        if a + first < b:
            spans.append((int(a + first), int(b)))
    return out, spans


def _rates_latch(rates: npt.NDArray[np.float64], held: int, limit: float) -> int:
    """The first window (of one flight's, in order) at which the median of the windows so far,
    ``held`` of them or more, is above ``limit``; ``len(rates)`` where none is."""
    seen = RunningMedian()
    for k, r in enumerate(rates):
        seen.add(float(r))
        if len(seen) >= held and seen.median() > limit:
            return k
    return len(rates)
