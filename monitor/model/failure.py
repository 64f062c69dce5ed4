"""Motor and ESC failure detection: a physics rule on every sample of the motor outputs, ESC RPM
and body rates, beside the damage model (which sizes blade damage over seconds).

A failed motor is named with its kind:

* ``dead``: the rotor gives no thrust. Seen as the RPM collapsing while the output asks for at
  least what the other motors get (where ESC telemetry reports RPM); as the RPM stopping at any
  output: far under the least the motor turned this flight at no higher an output (a flying motor
  turned down to MOT_SPIN_MIN still turns at its ESC's idle speed, so this names the second of two
  dead motors, which the loop has turned down fighting the first), or near zero well above
  MOT_SPIN_MIN; or, from the outputs alone, as the controller's sustained demand for the moment
  that motor no longer gives: the outputs, decomposed on the frame's mixer factors
  (``monitor.pipeline.frames``), ask for a roll/pitch moment along that motor's own roll and pitch
  factors (its position) on ``demand_samples`` of the last ``demand_window`` samples, the last of
  them one (yaw is left out: the mixer gives it up first when an output saturates; one sample off
  aim, a gust on the other axis, does not restart the count), with that motor's own output raised
  ``demand_own_min`` above the others' median, its far side turned down ``demand_far_min`` below
  it, and, unless that output is at MOT_SPIN_MAX, the collective not fallen ``demand_fall_max``
  below its mean 1-3 s before (a lost motor takes thrust away; a motor frozen above what it is
  asked gives thrust that the loop takes back from the collective, turning it down and its
  opposite up, which the moments alone would read as a lost opposite). A sample whose demand is
  only ``demand_low_min`` is a hit too where the collective has risen ``demand_rise`` above that
  mean: a lost motor takes its share of the thrust and the loop holding the height raises the
  collective at once, which a gust's moment does not ask for (a vehicle with the margin to hold
  the lost moment does so with a demand under ``demand_min``). And on the frames whose lost
  motor asks less than hexa-X's (the octas), a lower demand, ``demand_low_min`` at a cosine of
  ``demand_low_cos``, for ``demand_low_samples`` samples with that motor's output under
  MOT_SPIN_MAX (an octa holds a lost motor with seven others, often under ``demand_min`` until
  a manoeuvre asks for more), whatever the collective. The flight controller only commands
  moments, so a healthy manoeuvre asks for them briefly; a lost motor makes the demand last,
  aimed at it, and the loop answers with the full moment of its share of thrust: that motor up,
  its far side down. A demand aimed at a motor whose own output is not raised comes from its
  opposite turned down instead (a motor giving more than it is asked), and one whose far side
  hardly moves from a motor frozen a little below what it is asked, its output wound up to
  MOT_SPIN_MAX: both stuck (below). Where two motors share a position (the coaxial pairs of an
  octa-quad, spinning apart) the outputs' yaw demand tells them apart: the loop asks for more of
  the lost motor's own reaction torque. Once a motor has failed this rule names no other (the
  loop then fights the known failure).
* ``forced``: the motor's output no longer comes from the mixer: it reads below anything
  ArduPilot's mixer sends a flying motor (``MOT_SPIN_MIN``), or holds one exact value between the
  mixer's limits (MOT_SPIN_MIN, MOT_SPIN_MAX) for ``held_samples`` samples while the other outputs
  move, or its ``SERVOn_FUNCTION`` is switched
  away from the motor while flying (the channel taken from the autopilot). The motor is read on the
  output channel the parameters gave it when the detector was built, whatever happens to them.
* ``stuck``: the RPM no longer follows the output. Over the last ``stuck_samples`` ESC samples
  each motor's log RPM is regressed on its output (the output at the sample's time), both
  averaged in blocks of ``stuck_block`` samples (the output's fast noise, which no motor follows,
  averaged out): a healthy motor's speed rises with its output, a frozen one's does not. A sample
  is a hit when the motor's output varied (block means' standard deviation at least
  ``stuck_output_std`` of the output range), its slope is below ``stuck_slope_ratio`` of the
  median slope of the other motors whose outputs varied, that median is at least
  ``stuck_min_slope`` (their speeds do follow), and its log RPM varied less than
  ``stuck_flat_ratio`` of the others' median (a healthy motor whose output only answers a
  disturbance of its speed, as in a gust, has a slope near zero too, but its speed moves);
  ``stuck_confirm`` hits in a row name it. From the outputs alone (no ESC telemetry): an output
  held at a mixer limit, MOT_SPIN_MIN or MOT_SPIN_MAX, alone, for ``pinned_samples`` samples in
  a row while the others' median stays mid-range: the loop has turned that motor as far as the
  mixer goes and its speed has not followed (a quad-X, which has no spare motor for yaw, pins a
  frozen motor's output within seconds; a hexa-X's loop mostly flies around it). The other
  motors are the reference, so what every ESC's telemetry shares (its lag, its filtering, the
  motors' time constant) cancels; the ESC's measurement noise is uncorrelated with the output
  and leaves the slope near zero. Once a motor has failed this rule names no other (the loop
  then pins the outputs at their limits, where no speed follows them). And on the six-motor
  frames, from the outputs alone: the outputs' roll, pitch and yaw demand following the
  collective along one motor's mixer column over the last ``collective_samples`` samples (the
  slope times the square root of the fit's r^2 at least ``collective_min``, the collective's sd
  at least ``collective_std``, ``collective_confirm`` hits in a row): a frozen motor gives the
  same thrust whatever the vehicle asks, so in a climb or a turn the loop asks for its moment
  in proportion to the change; one still hovering where it froze shows nothing.
* ``intermittent``: the RPM collapses and comes back (ESC desync), twice within
  ``intermittent_window_s``, or a ``dead`` motor recovers. From the outputs alone: a motor named
  dead whose demand goes away, every output back together (within ``recover_spread`` of their
  median once the vehicle's trim is taken out: each output's median offset from the outputs'
  median in this flight's healthy flight before the failure, ``trim_samples`` of it at least;
  mid-range; for ``recover_samples`` samples), and returns, aimed at it again, within
  ``intermittent_window_s``: a dead motor's moment is missing for as long as the vehicle flies,
  so its outputs never come together (and a stall too short to raise the demand shows nothing).
  The octa frames hold a lost motor with every output together; there the recovery is the
  motor's own: its output back within ``recover_own`` of the others' median and the demand
  along it within ``recover_own`` of none (a dead motor's output stays raised, its moment
  asked for).

A failure is latched until the vehicle disarms; a change of kind is reported again. The rules run
only while flying: armed (or no arming stream) with the mean output above ``flying_min`` for
``flying_s``, and until it has stayed at or below it for ``flying_s`` (a landing) or the vehicle
disarms: a dip of the outputs in flight (a gust, the loop cutting the thrust for a moment) is
still flight, its samples not judged. ``docs/multi-fault.md`` has the measured delays and false
alarms.
"""

from __future__ import annotations

import logging
import math
from collections import deque
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from itertools import islice
from pathlib import Path

import numpy as np
import numpy.typing as npt

from monitor.errors import ConfigError
from monitor.logs.logdata import Sample
from monitor.logs.readers import iter_log_samples, load_log
from monitor.model.stats import RunningMedian
from monitor.pipeline.frames import FRAMES, Frame, detect_frame
from monitor.pipeline.params import ParamTimeline
from monitor.validate import flag, integer, positive

log = logging.getLogger(__name__)

KINDS = ("dead", "forced", "stuck", "intermittent")
KIND_CODE = {"dead": 1, "stuck": 2, "intermittent": 3, "forced": 4}  # fdi_rotor_failure_kind
_STOP_BIN = 0.01  # output bins of the stop rule's envelope (fraction of the output range)
_STOP_LAG_SAMPLES = 4  # the stop rule's outputs: this ESC sample's and the three before
_RPM_MEMORY = 64  # a motor reads RPM while one of its last this many ESC readings is above zero
_STALL_MEMORY = 10_000  # samples: "never" for the collective rule
_FALL_SAMPLES, _FALL_FROM = 30, 20  # the thrust check's 3 s of collectives, its first 2 s
# and it judges only a motor whose output is not this near MOT_SPIN_MAX: with an output at its
# limit ArduPilot's mixer lowers the collective itself to keep the roll and pitch asked for
_NEAR_MAX = 0.05
_TRIM_MEMORY = 3_000  # samples (5 min at 10 Hz) of healthy flight that the trim is learnt from


def lost_motor_demand(frame: Frame) -> float:
    """The roll/pitch demand (in output fractions, per unit of a motor's output) that the loss of
    one motor asks of the others, the median over the frame's motors: |(B^T B)^-1 b_j| for the
    mixer's roll and pitch factors B. More motors share a lost one's moment, so it asks less."""
    b = np.array([[m.roll, m.pitch] for m in frame.motors])
    per = np.linalg.norm(np.linalg.solve(b.T @ b, b.T), axis=0)
    return float(np.median(per))


# the outputs' demand threshold was set on hexa-X, the validated frame whose lost motor asks the
# least (quad-X 0.71, hexa-X 0.60); a frame whose lost motor asks less (octa-X 0.46, octa-quad-X
# 0.35) has the threshold scaled by the ratio: its healthy demands shrink alike, for the same
# disturbance moment shared by more motors
_REFERENCE_DEMAND = lost_motor_demand(FRAMES["hexa-x"])


def demand_scale(frame: Frame) -> float:
    """The factor on ``demand_min`` for a frame (1 for quad-X and hexa-X)."""
    return min(1.0, lost_motor_demand(frame) / _REFERENCE_DEMAND)


@dataclass(frozen=True)
class FailureConfig:
    """Thresholds of the rules (module docstring); outputs as fractions of MOT_PWM_MIN..MAX."""

    enabled: bool = True
    flying_min: float = 0.25  # mean output fraction above which the vehicle is flying
    flying_s: float = 1.0  # that long above it to be flying, that long at or below it to land
    rpm_collapse_ratio: float = 0.35  # RPM below this fraction of the others' median: collapsed
    rpm_recover_ratio: float = 0.6
    # stopped: RPM below this fraction of the least the motor turned at no higher an output
    rpm_stop_ratio: float = 0.35
    rpm_stopped_ratio: float = 0.1  # or below this of the others' median, well above MOT_SPIN_MIN
    stop_support: int = 3  # ESC samples at those outputs before the stop rule may judge
    # and that least is this share of the motor's top RPM of the flight at least (an idle speed:
    # a motor whose RPM reads near zero at its lowest outputs cannot show a stop there)
    stop_idle_share: float = 0.15
    confirm_samples: int = 2  # consecutive samples for dead (RPM) and forced (cut)
    cut_fraction: float = 0.5  # output below this fraction of MOT_SPIN_MIN while flying: cut
    held_samples: int = 5
    held_others_move: float = 0.04  # another output moved this much while one held its value
    demand_min: float = 0.3  # moment demand along one motor's factors (output fraction)
    demand_cos: float = 0.9
    demand_samples: int = 3
    demand_window: int = 4  # samples that the demand_samples hits lie within, the last a hit
    # and the collective (the outputs' mean) not fallen this far below its mean 1-3 s before
    # (output fraction): a lost motor takes thrust away and the loop raises the collective; a
    # motor frozen above what it is asked gives thrust that the loop takes back from it
    demand_fall_max: float = 0.08
    # and the motor's own output this far above the others' median (output fraction): the loop
    # asks a motor that gives nothing for more; a demand aimed at a motor whose output is not
    # raised comes from its opposite turned down (a motor giving more than it is asked)
    demand_own_min: float = 0.15
    # and its far side (the motors more than 127 degrees from it) turned down this far below the
    # others' median: a motor that gives nothing costs its whole share of thrust and the loop
    # answers with the full moment; one frozen near what it is asked costs the difference, its
    # output winds up to the limit and the far side hardly moves (the pinned rule's, below)
    demand_far_min: float = 0.15
    # or a lower demand, held longer and more squarely aimed (an octa holds a lost motor's
    # moment with a demand under demand_min until a manoeuvre asks for more)
    demand_low_min: float = 0.22
    demand_low_cos: float = 0.95
    demand_low_samples: int = 6
    # or, on any frame, that lower demand aimed as a hit is (demand_cos, demand_own_min,
    # demand_far_min), with the collective risen this far above its mean 1-3 s before: a lost
    # motor takes its share of the thrust, and the loop that holds the height raises the
    # collective at once (a gust's moment asks for no more thrust)
    demand_rise: float = 0.04
    pinned_samples: int = 15  # an output at a mixer limit this long, the others mid-range: stuck
    pinned_margin: float = 0.01  # how near MOT_SPIN_MIN / MOT_SPIN_MAX counts as at the limit
    stuck_samples: int = 40  # ESC samples regressed (4 s at 10 Hz)
    stuck_block: int = 5  # samples averaged into one point of the regression
    stuck_output_std: float = 0.01  # output sd (fraction of the range) that the RPM must show
    stuck_slope_ratio: float = 0.1  # log-RPM-on-output slope below this of the others': a hit
    stuck_min_slope: float = 0.2  # the others' median slope (log RPM per output range) at least
    stuck_flat_ratio: float = 0.3  # and its log-RPM sd below this of the others' median sd
    stuck_confirm: int = 10  # hits in a row
    # outputs only, six-motor frames: the outputs' moment demand following the collective
    collective_samples: int = 100  # samples regressed (10 s at 10 Hz)
    collective_std: float = 0.03  # the collective's sd over them at least (output fraction)
    collective_min: float = 0.25  # slope along one motor's mixer column x sqrt(r^2): a hit
    collective_confirm: int = 10  # hits in a row
    # and the slope's roll/pitch part this share of it at least, aimed at that motor's position
    # (cosine in that plane): a yaw that moves the collective asks for a spin direction
    collective_rp_share: float = 0.4
    collective_cos: float = 0.8
    intermittent_window_s: float = 10.0
    # outputs only: a dead motor's demand gone (every output this near their median, this long)
    # and back: intermittent
    recover_spread: float = 0.1
    recover_samples: int = 5
    # on the octa frames, which hold a lost motor with every output that near the others: the
    # motor's own output within this of the others' median and the demand along it within this
    # of none (a dead motor's stays raised, its demand asked for, as long as the vehicle flies)
    recover_own: float = 0.08
    # the vehicle's trim, each output's median offset from the outputs' median while no motor has
    # failed, taken out before the spread is judged (a healthy vehicle flies with some outputs
    # a tenth of the range above the others: its CG, its motors), from this many samples on
    trim_samples: int = 50

    def __post_init__(self) -> None:
        flag(self, "failure", "enabled")
        counts = [f.name for f in fields(self) if f.type in (int, "int")]
        integer(self, "failure", *counts, lo=1)
        positive(self, "failure", *(f.name for f in fields(self) if f.type in (float, "float")))
        if not self.demand_samples <= self.demand_window <= 64:
            raise ConfigError(
                f"failure.demand_window: {self.demand_window}; from demand_samples "
                f"({self.demand_samples}) to 64 (the samples its hits lie within)"
            )

    @classmethod
    def from_mapping(cls, data: Mapping[str, object]) -> FailureConfig:
        known = {f.name for f in fields(cls)}
        for key in data:
            if key not in known:
                raise ConfigError(f"failure.{key}: unknown key; known: {', '.join(sorted(known))}")
        return cls(**data)  # type: ignore[arg-type]


@dataclass(frozen=True)
class Failure:
    motor: int  # ArduPilot motor number, 1-based
    kind: str  # one of KINDS
    t_s: float  # vehicle time of the sample that decided it
    rule: str  # what showed it, for the log

    @property
    def text(self) -> str:
        """The STATUSTEXT (50 characters at most)."""
        return f"FDI: motor {self.motor} failed ({self.kind})"


@dataclass
class _Motor:
    cut: int = 0
    collapsed: int = 0
    recovered: int = 0
    demand: int = 0  # the demand rule's hits of the last demand_window samples, a bit each
    demand_low: int = 0
    pinned: int = 0
    collective: int = 0  # the collective rule's hits in a row
    stalled: int = _STALL_MEMORY  # samples since the outputs last asked a lost motor's demand of it
    together: int = 0  # outputs-only intermittent rule: samples with every output together
    recovered_t: float | None = None  # the last sample ending recover_samples of them
    again: int = 0  # and the demand along this motor since: a bit per sample, as ``demand``
    again_low: int = 0  # the same, of the lower demand (the octa frames)
    demand_named: bool = False  # named dead by the outputs' demand rule
    held: int = 0
    held_value: float = math.nan
    held_others_lo: npt.NDArray[np.float64] | None = None
    held_others_hi: npt.NDArray[np.float64] | None = None
    rpm: float = math.nan
    # ESC readings since the last one above zero (``_RPM_MEMORY``: none yet, or none lately)
    since_rpm: int = _RPM_MEMORY
    # (time, output, log RPM) at each ESC sample while flying: the stuck rule's regression
    tracking: deque[tuple[float, float, float]] = field(default_factory=lambda: deque(maxlen=256))
    stuck_hits: int = 0
    # the stuck rule's regression of ``tracking`` as it stands (None: not computed since the
    # last sample), read by every motor's rule until this motor's next ESC sample
    fit: tuple[float | None, float | None] | None = None
    collapses: deque[float] = field(default_factory=lambda: deque(maxlen=8))
    # the stop rule's envelope: per output bin (``_STOP_BIN``), the least RPM read there while
    # flying and how many readings; and the outputs at the motor's last ESC samples
    least_rpm: dict[int, tuple[float, int]] = field(default_factory=dict)
    u_recent: deque[float] = field(default_factory=lambda: deque(maxlen=_STOP_LAG_SAMPLES))
    stops: int = 0  # the stop rule's hits in a row
    rpm_top: float = 0.0  # the highest RPM the stop rule learnt from this flight
    kind: str = ""


def motor_channels(frame: Frame, params: Mapping[str, float]) -> tuple[int, ...]:
    """Output channel of each motor from SERVOn_FUNCTION (= 32 + motor); 1..N where absent."""
    by_motor: dict[int, int] = {}
    for n in range(1, 17):
        fn = params.get(f"SERVO{n}_FUNCTION")
        if fn is not None and 33 <= int(fn) <= 32 + frame.rotor_count:
            by_motor.setdefault(int(fn) - 32, n)
    return tuple(by_motor.get(k, k) for k in range(1, frame.rotor_count + 1))


class FailureDetector:
    """Samples in (``push``), failures out, as they are decided."""

    def __init__(
        self,
        frame: Frame,
        cfg: FailureConfig | None = None,
        params: Mapping[str, float] | None = None,
    ) -> None:
        p = dict(params or {})
        self.cfg = cfg or FailureConfig()
        self.frame = frame
        self.channels = motor_channels(frame, p)
        # MOT_PWM_MIN/MAX 0: ArduPilot takes the throttle channel's range (RC3_MIN/MAX)
        self.pwm_min = float(p.get("MOT_PWM_MIN", 0.0)) or float(p.get("RC3_MIN", 1000.0))
        self.pwm_max = float(p.get("MOT_PWM_MAX", 0.0)) or float(p.get("RC3_MAX", 2000.0))
        if self.pwm_max <= self.pwm_min:
            self.pwm_min, self.pwm_max = 1000.0, 2000.0
        self.spin_min = float(p.get("MOT_SPIN_MIN", 0.15))
        self.spin_max = float(p.get("MOT_SPIN_MAX", 0.95))
        # roll and pitch only: ArduPilot's mixer gives yaw up first when an output saturates, and
        # every motor of a frame has its own direction in the roll-pitch plane
        b = np.array([[m.roll, m.pitch] for m in frame.motors])  # (R, 2)
        self._pinv = np.linalg.pinv(b)  # (2, R): outputs -> roll, pitch demand
        self._dirs = b / np.linalg.norm(b, axis=1, keepdims=True)  # (R, 2) each motor's direction
        # (R, R): j on the far side of i, more than 127 degrees away, or the farthest where none is
        cos = self._dirs @ self._dirs.T
        self._far = (cos < -0.6) | (cos <= cos.min(axis=1, keepdims=True) + 1e-9)
        scale = demand_scale(frame)
        self._demand_min = self.cfg.demand_min * scale
        self._demand_own_min = self.cfg.demand_own_min * scale
        self._demand_far_min = self.cfg.demand_far_min * scale
        # the lower demand only where more motors share a lost one's moment than on hexa-X (the
        # octa frames): a quad-X or hexa-X loop cannot hold it inside the mixer's range for long,
        # and there a lower demand is more often a stuck motor's opposite, raised
        # the lower demand with the collective risen, on every frame (what a gust's moment does
        # not do), and held without it only where more motors share the lost one's moment
        self._demand_rise_min = self.cfg.demand_low_min * scale
        self._demand_low_min = self._demand_rise_min if scale < 1.0 else math.inf
        # the outputs-only intermittent rule's recovery: every output together where the loop
        # cannot hold a lost motor so (quad-X, hexa-X); the motor's own output and demand where
        # it can (an octa holds one with every output within recover_spread of the others)
        self._recovery_by_spread = scale >= 1.0
        self._spin = np.array([m.rotation for m in frame.motors], dtype=np.float64)
        # the collective rule (six-motor frames, outputs only): each motor's mixer column
        # (roll, pitch, yaw), and the outputs -> those demands
        b3 = np.column_stack([b, self._spin])
        self._pinv3 = np.linalg.pinv(b3)  # (3, R)
        self._cols = b3 / np.linalg.norm(b3, axis=1, keepdims=True)
        self._collective_on = len(frame.motors) == 6
        # the last collective_samples (collective, roll, pitch, yaw demand), in no order (the
        # regression does not need one): row ``_n % collective_samples`` is written next
        self._recent = np.zeros((self.cfg.collective_samples, 4))
        self._n = 0
        # the motors at the same position as each (coaxial twins), itself included
        self._twins = [
            [j for j in range(len(b)) if np.allclose(b[j], b[i], atol=1e-6)] for i in range(len(b))
        ]
        self.failed: dict[int, Failure] = {}
        self._m = [_Motor() for _ in frame.motors]
        self._trim = [RunningMedian() for _ in frame.motors]
        self._armed: bool | None = None
        self._flying_since: float | None = None
        self._low_since: float | None = None  # the outputs low since then, while flying
        self._u: npt.NDArray[np.float64] | None = None
        # the collective of the last samples while flying, the demand rule's thrust check
        self._collectives: deque[float] = deque(maxlen=_FALL_SAMPLES)
        self._window_mask = (1 << self.cfg.demand_window) - 1  # the demand rule's hits kept
        self._t = -math.inf

    # -- input ---------------------------------------------------------------------------
    def push(self, s: Sample) -> list[Failure]:
        self._t = max(self._t, s.t_s)
        if s.stream == "armed":
            armed = s.values.get("armed", 0.0) > 0.5
            if self._armed and not armed:
                self.reset()
            self._armed = armed
            return []
        if s.stream.startswith("esc") and s.stream[3:].isdigit():
            return self._esc(int(s.stream[3:]), s)
        if s.stream == "motors":
            return self._outputs(s)
        return []

    def set_param(self, t_s: float, name: str, value: float) -> list[Failure]:
        """A parameter seen while running: a motor's output switched away from it is forced."""
        if not (name.startswith("SERVO") and name.endswith("_FUNCTION")) or not math.isfinite(
            value
        ):
            return []
        try:
            ch = int(name[5:-9])
        except ValueError:
            return []
        if ch not in self.channels:
            return []
        motor = self.channels.index(ch) + 1
        if int(value) == 32 + motor or not self._flying(t_s):
            return []
        return self._fail(motor, "forced", t_s, f"{name} set to {value:g} while flying")

    def reset(self) -> None:
        """A new flight: every latched failure and rule state forgotten."""
        self.failed.clear()
        self._m = [_Motor() for _ in self.frame.motors]
        self._trim = [RunningMedian() for _ in self.frame.motors]
        self._landed()

    # -- rules ---------------------------------------------------------------------------
    def _landed(self) -> list[Failure]:
        self._flying_since = self._low_since = None
        self._collectives.clear()
        self._n = 0
        return []

    def _flying(self, t_s: float) -> bool:
        return self._flying_since is not None and t_s - self._flying_since >= self.cfg.flying_s

    def _outputs(self, s: Sample) -> list[Failure]:
        pwm = np.array([s.values.get(f"c{ch}", math.nan) for ch in self.channels])
        if not np.all(np.isfinite(pwm)):
            return []
        u = (pwm - self.pwm_min) / (self.pwm_max - self.pwm_min)
        self._u = u
        cfg = self.cfg
        ok = [k for k in range(len(u)) if k + 1 not in self.failed]
        armed = self._armed is not False and len(ok) > 0
        # the collective: the outputs' mean, a failed motor's left out (the rules that read it
        # judge only while none has failed, when it is every output's)
        collective = float(np.mean(u[ok])) if ok else math.nan
        if armed and collective > cfg.flying_min:
            self._low_since = None
        elif armed and self._flying(s.t_s):
            # a dip of the outputs in flight (a gust, the loop cutting the thrust for a moment)
            # is not judged, nor is it a landing unless they stay low for flying_s: the rules
            # judge on from the next sample above it (every output cut is the motors stopped)
            if self._low_since is None:
                self._low_since = s.t_s
            return self._landed() if s.t_s - self._low_since >= cfg.flying_s else []
        else:
            return self._landed()
        if self._flying_since is None:
            self._flying_since = s.t_s
        if not self._flying(s.t_s):
            return []
        if not self.failed and len(self._trim[0]) < _TRIM_MEMORY:
            med = float(np.median(u))
            for k, trim in enumerate(self._trim):
                trim.add(float(u[k]) - med)
        out = self._cut_and_held(s.t_s, pwm, u)
        out += self._demand(s.t_s, u, collective)
        out += self._pinned(s.t_s, pwm, u)
        out += self._collective(s.t_s, u, collective)
        out += self._comes_back(s.t_s, u)
        return out

    def _cut_and_held(
        self, t: float, pwm: npt.NDArray[np.float64], u: npt.NDArray[np.float64]
    ) -> list[Failure]:
        cfg, out = self.cfg, []
        for k, m in enumerate(self._m):
            m.cut = m.cut + 1 if u[k] < cfg.cut_fraction * self.spin_min else 0
            if m.cut >= cfg.confirm_samples:
                out += self._fail(k + 1, "forced", t, f"output {pwm[k]:.0f} us while flying")
            others = np.delete(u, k)
            mid = self.spin_min + 0.01 < u[k] < self.spin_max - 0.01  # not clamped by the mixer
            if mid and abs(pwm[k] - m.held_value) < 0.5:
                m.held += 1
                assert m.held_others_lo is not None and m.held_others_hi is not None
                m.held_others_lo = np.minimum(m.held_others_lo, others)
                m.held_others_hi = np.maximum(m.held_others_hi, others)
                moved = float(np.max(m.held_others_hi - m.held_others_lo))
                if m.held >= cfg.held_samples and moved >= cfg.held_others_move:
                    out += self._fail(k + 1, "forced", t, f"output held at {pwm[k]:.0f} us")
            else:
                m.held, m.held_value = 1, float(pwm[k])
                m.held_others_lo, m.held_others_hi = others.copy(), others.copy()
        return out

    def _aimed(self, u: npt.NDArray[np.float64]) -> tuple[int, float, bool, bool, bool]:
        """The outputs' roll/pitch demand: the motor it is aimed at, its size along that motor,
        and whether it is the demand rule's hit, its lower demand's, and aimed as a hit is (at
        any size)."""
        cfg = self.cfg
        a = self._pinv @ (u - u.mean())  # (2,)
        norm = float(np.linalg.norm(a))
        score = self._dirs @ a  # (R,)
        k = int(np.argmax(score))
        if len(self._twins[k]) > 1:  # a coaxial pair: the one whose reaction torque is asked for
            yaw = float(self._spin @ (u - u.mean()))
            k = next((j for j in self._twins[k] if self._spin[j] * yaw > 0), k)
        med = float(np.median(np.delete(u, k)))
        lowered = med - float(np.min(u[self._far[k]])) >= self._demand_far_min
        raised = u[k] - med >= self._demand_own_min and lowered
        aimed = score[k] >= cfg.demand_cos * norm and raised
        hit = aimed and score[k] >= self._demand_min
        # the lower demand where the loop holds the lost moment inside the mixer's range: an
        # output at MOT_SPIN_MAX is the pinned rule's, which names it stuck
        low = (
            score[k] >= self._demand_low_min
            and score[k] >= cfg.demand_low_cos * norm
            and raised
            and u[k] < self.spin_max - cfg.pinned_margin
        )
        return k, float(score[k]), hit, low, aimed

    def _counted(self, bits: int, now: bool) -> tuple[int, bool]:
        """One sample's hit added to a motor's last ``demand_window`` (a bit each), and whether
        that names it: ``demand_samples`` hits among them, this sample one."""
        bits = ((bits << 1) | now) & self._window_mask
        return bits, now and bits.bit_count() >= self.cfg.demand_samples

    def _demand(self, t: float, u: npt.NDArray[np.float64], collective: float) -> list[Failure]:
        """The outputs' roll/pitch/yaw demand along one motor's factors, lasting."""
        cfg = self.cfg
        if self.failed:  # the loop now fights a known failure: its demand names no other motor
            return []
        k, score, hit, low, aimed = self._aimed(u)
        self._collectives.append(collective)
        if len(self._collectives) == self._collectives.maxlen:
            before = float(np.fromiter(islice(self._collectives, _FALL_FROM), float).mean())
            if before - collective >= cfg.demand_fall_max and u[k] < self.spin_max - _NEAR_MAX:
                hit = low = False
            elif collective - before >= cfg.demand_rise and aimed:
                hit = hit or score >= self._demand_rise_min  # thrust lost: the lower demand
        out = []
        for j, m in enumerate(self._m):
            stall = j == k and score >= self._demand_min
            m.stalled = 0 if stall else min(m.stalled + 1, _STALL_MEMORY)
            m.demand, held = self._counted(m.demand, hit and j == k)
            m.demand_low = m.demand_low + 1 if low and j == k else 0
            lasting = held or m.demand_low >= cfg.demand_low_samples
            if lasting and not self._has_rpm():
                out += self._fail(j + 1, "dead", t, f"moment demand {score:.2f} along it")
                m.demand_named = True
        return out

    def _comes_back(self, t: float, u: npt.NDArray[np.float64]) -> list[Failure]:
        """Outputs only: a motor named dead whose demand goes away and comes back is
        intermittent. A dead motor costs its moment for as long as the vehicle flies, so the
        loop never again flies with every output near the others; one whose ESC desyncs and
        recovers gives its thrust back between its stalls: the outputs come together (every one
        within ``recover_spread`` of their median, the vehicle's healthy trim taken out
        (``_trim_offsets``), mid-range, for ``recover_samples`` samples)
        and the next stall asks for the same demand along it again (the demand rule's hit on
        ``demand_samples`` of the last ``demand_window`` samples, the last of them one, within
        ``intermittent_window_s`` of the recovery; the collective's checks, which need the
        history before a failure, left out). Judged only for a motor the demand rule named,
        while it is the one failed (a second failure changes the balance). The octa frames' loop
        can hold a lost motor with every output that near the others; there the motor itself
        tells: its own output within ``recover_own`` of the others' median and the demand along
        it within ``recover_own`` of none, for ``recover_samples`` samples (a dead motor's
        output stays raised and its moment asked for), and the demand back is the demand rule's
        hit or its lower demand's."""
        cfg = self.cfg
        if len(self.failed) != 1:
            return []
        motor = next(iter(self.failed))
        m = self._m[motor - 1]
        if m.kind != "dead" or not m.demand_named:
            return []
        med = float(np.median(u))
        if self._recovery_by_spread:
            v = u - self._trim_offsets()
            together = float(np.max(np.abs(v - np.median(v)))) <= cfg.recover_spread
        else:
            j = motor - 1
            own = float(u[j] - np.median(np.delete(u, j)))
            along = float(self._dirs[j] @ (self._pinv @ (u - u.mean())))
            together = abs(own) < cfg.recover_own and abs(along) < cfg.recover_own
        together = together and self._mid_range(med)
        m.together = m.together + 1 if together else 0
        if m.together >= cfg.recover_samples:
            m.recovered_t = t
        if m.recovered_t is None or t - m.recovered_t > cfg.intermittent_window_s:
            m.again = m.again_low = 0
            return []
        k, score, hit, low, _ = self._aimed(u)
        m.again, back = self._counted(m.again, hit and k == motor - 1)  # as the demand rule
        m.again_low = m.again_low + 1 if low and k == motor - 1 else 0
        if not back and m.again_low < cfg.demand_low_samples:
            return []
        return self._fail(
            motor,
            "intermittent",
            t,
            f"moment demand {score:.2f} along it again, after it went away",
        )

    def _pinned(
        self, t: float, pwm: npt.NDArray[np.float64], u: npt.NDArray[np.float64]
    ) -> list[Failure]:
        """Outputs only: a motor whose output sits at a mixer limit (MOT_SPIN_MIN or MOT_SPIN_MAX)
        while the others' median stays mid-range is one whose speed no longer follows its
        output: the loop turns it down (or up) as far as the mixer goes and the moment does not
        come. It must be alone at that limit: a healthy manoeuvre pins an output for a moment,
        a yaw pins a whole spin direction and a full climb every motor."""
        cfg = self.cfg
        if self.failed or self._has_rpm():  # with RPM the stuck rule judges the speed itself
            for m in self._m:
                m.pinned = 0
            return []
        out = []
        low = u <= self.spin_min + cfg.pinned_margin
        high = u >= self.spin_max - cfg.pinned_margin
        for k, m in enumerate(self._m):
            alone = (low[k] and low.sum() == 1) or (high[k] and high.sum() == 1)
            mid = self._mid_range(float(np.median(np.delete(u, k))))
            m.pinned = m.pinned + 1 if alone and mid else 0
            if m.pinned >= cfg.pinned_samples:
                side = "MOT_SPIN_MIN" if low[k] else "MOT_SPIN_MAX"
                out += self._fail(k + 1, "stuck", t, f"output held at {side} ({pwm[k]:.0f} us)")
        return out

    def _collective(self, t: float, u: npt.NDArray[np.float64], collective: float) -> list[Failure]:
        """Outputs only, six-motor frames: a motor frozen at its speed gives the same thrust
        whatever the collective, so when the vehicle asks for more thrust (a climb, a turn) the
        others give it and the loop asks for that motor's moment: its roll, pitch and yaw column
        of the mixer, in proportion to the change of the collective since the freeze. Over the
        last ``collective_samples`` samples the outputs' (roll, pitch, yaw) demand is regressed
        on the collective (their mean), which must have varied (sd ``collective_std``); the
        slope along each motor's column, times the square root of the fit's r^2, is a hit for
        the motor it is largest along at ``collective_min`` or more, and ``collective_confirm``
        hits in a row name it stuck. A weaker motor or a damaged blade makes the demand follow
        the thrust itself, a small slope; the airflow and the gusts move the demand whatever the
        collective, a poor fit. Yaw tells a motor from its opposite and its neighbours, which
        spin the other way."""
        cfg = self.cfg
        if not self._collective_on or self.failed or self._has_rpm():
            self._n = 0
            for m in self._m:
                m.collective = 0
            return []
        w = cfg.collective_samples
        self._recent[self._n % w, 0] = collective
        self._recent[self._n % w, 1:] = self._pinv3 @ (u - collective)
        self._n += 1
        if self._n < w:
            return []
        centred = self._recent - self._recent.mean(axis=0)
        cc, aa = centred[:, 0], centred[:, 1:]  # the collective, the (roll, pitch, yaw) demand
        var = float(cc @ cc)
        k, score = -1, 0.0
        if math.sqrt(var / w) >= cfg.collective_std:
            slope = (cc @ aa) / var  # (3,)
            resid = aa - np.outer(cc, slope)
            r2 = 1.0 - float((resid**2).sum()) / max(float((aa**2).sum()), 1e-12)
            along = self._cols @ slope
            k = int(np.argmax(along))
            score = float(along[k]) * math.sqrt(max(r2, 0.0))
            # a yaw that moves the collective asks for a spin direction, not one motor: the
            # slope's roll/pitch part must be aimed at the motor's position and not be small
            rp = float(np.linalg.norm(slope[:2]))
            aimed = float(self._dirs[k] @ slope[:2]) >= cfg.collective_cos * rp
            if rp < cfg.collective_rp_share * float(np.linalg.norm(slope)) or not aimed:
                score = 0.0
        out = []
        for j, m in enumerate(self._m):
            # a motor that stalls and recovers (an ESC desync) asks the whole lost demand of it
            # now and then: the demand rule's, which tells intermittent from dead
            calm = m.stalled >= cfg.collective_samples
            m.collective = (
                m.collective + 1 if j == k and score >= cfg.collective_min and calm else 0
            )
            if m.collective >= cfg.collective_confirm:
                why = f"moment demand follows the collective along it (slope {score:.2f})"
                out += self._fail(j + 1, "stuck", t, why)
        return out

    def _trim_offsets(self) -> npt.NDArray[np.float64]:
        """Each output's offset from the outputs' median in this flight's healthy flight before
        the first failure (``trim_samples`` of it at least; none before)."""
        if len(self._trim[0]) < self.cfg.trim_samples:
            return np.zeros(len(self._trim))
        return np.array([trim.median() for trim in self._trim])

    def _mid_range(self, x: float) -> bool:
        """An output fraction 0.1 or more inside MOT_SPIN_MIN..MOT_SPIN_MAX: one the mixer flies,
        clear of its limits."""
        return self.spin_min + 0.1 < x < self.spin_max - 0.1

    def _has_rpm(self) -> bool:
        """Every motor's ESC telemetry reads a speed: one of its last ``_RPM_MEMORY`` readings
        is above zero."""
        return all(m.since_rpm < _RPM_MEMORY for m in self._m)

    def _esc(self, channel: int, s: Sample) -> list[Failure]:
        if channel not in self.channels:
            return []
        k = self.channels.index(channel)
        rpm = s.values.get("rpm", math.nan)
        if not math.isfinite(rpm):
            return []
        m = self._m[k]
        m.rpm = rpm
        m.since_rpm = 0 if rpm > 0 else min(m.since_rpm + 1, _RPM_MEMORY)
        if self._u is None or not self._flying(s.t_s) or not self._has_rpm():
            m.tracking.clear()
            m.fit = None
            m.u_recent.clear()
            return []
        if rpm > 0:
            m.tracking.append((s.t_s, float(self._u[k]), math.log(rpm)))
            m.fit = None
        others = [o.rpm for j, o in enumerate(self._m) if j != k and j + 1 not in self.failed]
        if not others:
            return []
        ref = float(np.median(others))
        if ref <= 0:
            return []
        out = self._collapse(k, s.t_s, rpm / ref, rpm)
        out += self._stuck(k, s.t_s)
        return out

    def _collapse(self, k: int, t: float, ratio: float, rpm: float) -> list[Failure]:
        cfg, m, motor = self.cfg, self._m[k], k + 1
        assert self._u is not None
        u = self._u
        asks = u[k] >= self.spin_min + 0.1 and u[k] >= float(np.median(np.delete(u, k))) - 0.05
        below = self._stopped(k, rpm)  # always: it also learns the motor's envelope
        if ratio < cfg.rpm_collapse_ratio and asks:
            if m.collapsed == 0 and m.stops == 0:
                m.collapses.append(t)
            m.collapsed += 1
            m.recovered = 0
        elif ratio >= cfg.rpm_recover_ratio:
            m.recovered += 1
            m.collapsed = 0
        # a motor at MOT_SPIN_MIN + 0.1 or more turns at a fifth of full speed even without an
        # idle speed: near zero there, it stopped, at any output the others have
        near_zero = ratio < cfg.rpm_stopped_ratio and u[k] >= self.spin_min + 0.1
        if ratio < cfg.rpm_collapse_ratio and (below or near_zero):
            m.stops += 1
            if m.stops == cfg.confirm_samples and m.collapsed == 0:
                m.collapses.append(t)  # a stop counts once confirmed
            m.recovered = 0
        else:
            m.stops = 0
        out: list[Failure] = []
        if m.kind not in ("dead", "intermittent"):
            if m.collapsed >= cfg.confirm_samples:
                out += self._fail(motor, "dead", t, f"RPM at {ratio:.0%} of the others")
            elif m.stops >= cfg.confirm_samples:
                where = ", under its least at this output" if below else ""
                out += self._fail(
                    motor, "dead", t, f"RPM stopped ({ratio:.0%} of the others{where})"
                )
        recent = [c for c in m.collapses if t - c <= cfg.intermittent_window_s]
        back_again = m.kind == "dead" and m.recovered >= cfg.confirm_samples
        if back_again or (len(recent) >= 2 and m.recovered >= 1 and m.kind != "intermittent"):
            out += self._fail(motor, "intermittent", t, f"RPM collapsed {len(recent)}x, recovers")
        return out

    def _stopped(self, k: int, rpm: float) -> bool:
        """The stop rule: the motor's RPM is under ``rpm_stop_ratio`` of the least it read this
        flight at an output no higher than now (``stop_support`` readings at least). A motor's
        speed rises with its output, and a flying one turned down to MOT_SPIN_MIN still turns at
        its ESC's idle speed, so a healthy motor never reads far under its own envelope; a dead
        one reads zero at any output (the second of two dead motors, which the loop fighting the
        first has already turned down to MOT_SPIN_MIN, where the others' RPM says nothing). The
        rule judges only against a least of ``stop_idle_share`` of the motor's top RPM or more: a
        motor that reads almost no speed at its lowest outputs shows no stop there. Each
        reading enters at the highest of its output and the three before (a motor slowing after a
        fall of its output reads high for a moment) and is judged at the lowest (one speeding up
        reads low), so the motor's lag makes the rule miss, not fire."""
        cfg, m = self.cfg, self._m[k]
        assert self._u is not None
        u = float(self._u[k])
        m.u_recent.append(u)
        lo, hi = min(m.u_recent), max(m.u_recent)
        top = math.floor(lo / _STOP_BIN) + 1  # one bin of tolerance
        seen = [v for b, v in m.least_rpm.items() if b <= top]
        least = min((r for r, _ in seen), default=0.0)
        stopped = (
            sum(n for _, n in seen) >= cfg.stop_support
            and least >= cfg.stop_idle_share * m.rpm_top
            and rpm < cfg.rpm_stop_ratio * least
        )
        if not stopped and m.collapsed == 0 and m.stops == 0 and rpm > 0:
            m.rpm_top = max(m.rpm_top, rpm)
            b = math.floor(hi / _STOP_BIN)
            in_bin, n = m.least_rpm.get(b, (math.inf, 0))
            m.least_rpm[b] = (min(in_bin, rpm), n + 1)
        return stopped

    def _stuck(self, k: int, t: float) -> list[Failure]:
        cfg, m = self.cfg, self._m[k]
        if m.kind or m.collapsed or self.failed:  # the loop fights a known failure: its outputs
            return []  # pin the others' at their limits, where a speed need not follow them
        if m.collapses and len(m.tracking) >= cfg.stuck_samples:
            if m.collapses[-1] >= m.tracking[-cfg.stuck_samples][0]:
                m.stuck_hits = 0
                return []  # a collapse in the window: the intermittent rule's, not a slope
        slope, spread = self._tracking(m)
        if slope is None:
            m.stuck_hits = 0
            return []  # too few samples, or the output asked for no change the RPM could show
        others = [
            self._tracking(o) for j, o in enumerate(self._m) if j != k and j + 1 not in self.failed
        ]
        slopes = [b for b, _ in others if b is not None]
        spreads = [sd for _, sd in others if sd is not None]
        if not slopes or not spreads:
            return []
        ref = float(np.median(slopes))
        flat = spread is not None and spread < cfg.stuck_flat_ratio * float(np.median(spreads))
        if ref < cfg.stuck_min_slope or slope > cfg.stuck_slope_ratio * ref or not flat:
            m.stuck_hits = 0
            return []
        m.stuck_hits += 1
        if m.stuck_hits < cfg.stuck_confirm:
            return []
        return self._fail(
            k + 1,
            "stuck",
            t,
            f"RPM does not follow the output (slope {slope:.2f}, others {ref:.2f})",
        )

    def _tracking(self, m: _Motor) -> tuple[float | None, float | None]:
        """Over a motor's last ``stuck_samples`` ESC samples in blocks of ``stuck_block``: the
        slope of its log RPM on its output (None where its output varied too little) and the
        standard deviation of its log RPM; both None with fewer samples."""
        if m.fit is None:
            m.fit = self._fit(m)
        return m.fit

    def _fit(self, m: _Motor) -> tuple[float | None, float | None]:
        cfg = self.cfg
        b = cfg.stuck_block
        n = cfg.stuck_samples // b * b
        if n < 2 * b or len(m.tracking) < n:
            return None, None
        blocks = np.array(list(m.tracking)[-n:])[:, 1:].reshape(n // b, b, 2).mean(axis=1)
        u = blocks[:, 0] - blocks[:, 0].mean()
        r = blocks[:, 1] - blocks[:, 1].mean()
        spread = math.sqrt(float(r @ r) / len(r))
        var = float(u @ u) / len(u)
        if var < cfg.stuck_output_std**2:
            return None, spread
        return float(u @ r) / len(u) / var, spread

    def _fail(self, motor: int, kind: str, t: float, rule: str) -> list[Failure]:
        m = self._m[motor - 1]
        if m.kind and not (m.kind == "dead" and kind == "intermittent"):
            return []  # latched; only a dead motor that recovers changes its kind
        m.kind = kind
        f = Failure(motor, kind, round(t, 4), rule)
        self.failed[motor] = f
        log.warning("motor %d failed (%s) at %.2f s: %s", motor, kind, t, rule)
        return [f]


def detect_log(
    path: str | Path,
    frame: Frame | None = None,
    cfg: FailureConfig | None = None,
    rpm: bool = True,
    follow_params: bool = True,
) -> list[Failure]:
    """The failures a recorded log shows, in order: the samples as the monitor reads them, and a
    DataFlash log's parameter changes at their times (a motor's output switched away; not with
    ``follow_params`` False). ``rpm`` False leaves out the ESC telemetry. ``frame`` None: from the
    log's FRAME_CLASS / FRAME_TYPE (``FrameError`` without them)."""
    p = Path(path)
    data = load_log(p)
    timeline = ParamTimeline.from_records(data.param_records, data.params)
    params = dict(timeline.initial)
    changes = list(timeline.changes) if follow_params else []
    if frame is None:
        frame = detect_frame(params, data.messages)
    det = FailureDetector(frame, cfg, params)
    out: list[Failure] = []
    i = 0
    for s in iter_log_samples(p):
        while i < len(changes) and changes[i][0] <= s.t_s:
            out += det.set_param(*changes[i])
            i += 1
        if rpm or not s.stream.startswith("esc"):
            out += det.push(s)
    return out
