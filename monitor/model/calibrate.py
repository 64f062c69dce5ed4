"""Airframe calibration: a vehicle's healthy rotor baseline, learned from healthy flights.

A vehicle's own trim (CG offset, motor-to-motor spread, yaw trim) shifts its rotor channels by as
much as a few points of severity, so a model cannot reach 1-point accuracy on an airframe it has
never seen without knowing that vehicle's healthy baseline. The baseline is each rotor's *share*
of the rotor effort, averaged over the steady parts of one or more healthy flights:

* effort ``e_r`` is the ESC RPM (``rotor_channel == "rpm"``) or the motor output above its
  minimum, ``pwm_us - pwm_min_us`` (``"pwm"``);
* share ``s_r = exp(mean_t log e_r - mean_{t,j} log e_j)``: the geometric mean over rotors is 1;
* steady states: low body rates, small tilt and small vertical speed; each flight gives one share
  vector (median over its steady states, robust to gusts) and the flights are combined by their
  median (robust to one windy or odd flight).

Applied (``Calibration.apply``) before the model's normalisation, it maps the vehicle onto the
model's reference airframe: ``e_r <- e_r * ref_r / s_r`` where ``ref`` is the baseline the model
recorded for its own training airframe (ones when it recorded none).

``fdi-monitor calibrate LOG... --out airframe.yaml`` writes the YAML file read by
``Calibration.load`` (used by ``monitor.model.infer``, the daemon's ``calibration`` key and
``fdi-train evaluate --calibration``).
"""

from __future__ import annotations

import argparse
import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt
import yaml

from monitor.errors import ConfigError, FdiError, ModelError
from monitor.pipeline.params import ParamTimeline
from monitor.pipeline.timeline import DEFAULT_PWM_MIN_US, pwm_min_param

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
ArrayT = TypeVar("ArrayT")  # a numpy array or a torch tensor (rotor_log_share)

CALIBRATION_VERSION = 1


@dataclass(frozen=True)
class SteadyLimits:
    """What counts as a steady state for the baseline."""

    max_rate_radps: float = 0.15  # |p|, |q|, |r|
    max_tilt_rad: float = 0.10  # |roll|, |pitch|
    max_climb_mps: float = 0.3  # |w| (body z velocity, ~ vertical speed when level)
    min_states: int = 50  # fewer steady states than this: the flight is not used


@dataclass(frozen=True)
class Calibration:
    """One vehicle's healthy rotor baseline (see the module docstring)."""

    frame: str
    rotor_channel: str  # "rpm" | "pwm"
    share: tuple[float, ...]  # (R,) geometric mean 1
    pwm_min_us: float = DEFAULT_PWM_MIN_US
    n_flights: int = 1
    n_states: int = 0
    flight_spread: tuple[float, ...] = ()  # (R,) std of the per-flight log shares
    sources: tuple[str, ...] = field(default_factory=tuple)

    @property
    def rotor_count(self) -> int:
        return len(self.share)

    def effort(self, rotor: FloatArray) -> FloatArray:
        """Rotor channel values (..., R) to effort (positive)."""
        if self.rotor_channel == "pwm":
            return np.maximum(rotor - self.pwm_min_us, 1.0)
        return np.maximum(rotor, 1.0)

    def apply(
        self,
        x: npt.NDArray[np.floating[Any]],
        rotor_index: Sequence[int],
        reference_share: Sequence[float] | None = None,
    ) -> npt.NDArray[np.float32]:
        """Return a copy of raw windows ``x`` (..., F) with the rotor channels mapped onto the
        reference airframe; ``rotor_index`` gives the feature index of rotor 1..R."""
        if len(rotor_index) != self.rotor_count:
            raise ModelError(
                f"calibration has {self.rotor_count} rotors, the model has {len(rotor_index)}"
            )
        ref = np.ones(self.rotor_count) if reference_share is None else np.asarray(reference_share)
        gain = ref / np.asarray(self.share)  # (R,)
        out = np.array(x, dtype=np.float32, copy=True)
        idx = list(rotor_index)
        rotor = out[..., idx].astype(np.float64)
        if self.rotor_channel == "pwm":
            rotor = self.pwm_min_us + (rotor - self.pwm_min_us) * gain
        else:
            rotor = rotor * gain
        out[..., idx] = rotor.astype(np.float32)
        return out

    def in_model_order(self, order: Sequence[int], frame: str) -> Calibration:
        """This vehicle's baseline for a model of another motor numbering: ``order[k]`` is the
        vehicle motor (1-based) that the model's rotor ``k + 1`` reads
        (``monitor.pipeline.frames.position_permutation``), ``frame`` the model's frame."""
        if sorted(order) != list(range(1, self.rotor_count + 1)):
            raise ModelError(
                f"motor order {tuple(order)} is not a permutation of the calibration's "
                f"{self.rotor_count} rotors"
            )
        spread = tuple(self.flight_spread[m - 1] for m in order) if self.flight_spread else ()
        return replace(
            self, frame=frame, share=tuple(self.share[m - 1] for m in order), flight_spread=spread
        )

    # --- files -----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "version": CALIBRATION_VERSION,
            "frame": self.frame,
            "rotor_channel": self.rotor_channel,
            "share": [round(float(s), 6) for s in self.share],
            "pwm_min_us": float(self.pwm_min_us),
            "n_flights": int(self.n_flights),
            "n_states": int(self.n_states),
            "flight_spread": [round(float(s), 6) for s in self.flight_spread],
            "sources": list(self.sources),
        }

    def save(self, path: str | Path) -> None:
        text = "# fdi-monitor airframe calibration (fdi-monitor calibrate)\n"
        text += yaml.safe_dump(self.to_dict(), sort_keys=False)
        Path(path).write_text(text)

    @classmethod
    def from_dict(cls, data: Any, where: str = "calibration") -> Calibration:
        if not isinstance(data, dict):
            raise ConfigError(f"{where}: expected a mapping")
        for key in ("frame", "rotor_channel", "share"):
            if key not in data:
                raise ConfigError(f"{where}: missing key {key!r}")
        channel = data["rotor_channel"]
        if channel not in ("rpm", "pwm"):
            raise ConfigError(f"{where}: rotor_channel must be 'rpm' or 'pwm', got {channel!r}")
        share = data["share"]
        if not isinstance(share, list) or not share:
            raise ConfigError(f"{where}: share must be a non-empty list")
        try:
            values = tuple(float(s) for s in share)
            pwm_min = float(data.get("pwm_min_us", DEFAULT_PWM_MIN_US))
            spread = tuple(float(s) for s in data.get("flight_spread", []) or [])
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"{where}: share/pwm_min_us must be numbers ({exc})") from None
        if not all(math.isfinite(s) and 0.5 < s < 2.0 for s in values):
            raise ConfigError(f"{where}: share values must be finite and within (0.5, 2): {values}")
        return cls(
            frame=str(data["frame"]),
            rotor_channel=channel,
            share=values,
            pwm_min_us=pwm_min,
            n_flights=int(data.get("n_flights", 1)),
            n_states=int(data.get("n_states", 0)),
            flight_spread=spread,
            sources=tuple(str(s) for s in data.get("sources", []) or []),
        )

    @classmethod
    def load(cls, path: str | Path) -> Calibration:
        p = Path(path)
        try:
            data = yaml.safe_load(p.read_text())
        except OSError as exc:
            raise ConfigError(f"calibration file {p}: {exc.strerror or exc}") from None
        except yaml.YAMLError as exc:
            raise ConfigError(f"calibration file {p}: not valid YAML ({exc})") from None
        return cls.from_dict(data, where=f"calibration file {p}")

    def check(self, frame: str, rotor_channel: str) -> None:
        """Raise ``ModelError`` when this calibration is for another frame or rotor channel."""
        if frame != self.frame:
            raise ModelError(f"calibration is for frame {self.frame!r}, the data is {frame!r}")
        if rotor_channel != self.rotor_channel:
            raise ModelError(
                f"calibration is for rotor channel {self.rotor_channel!r}, "
                f"the data uses {rotor_channel!r}"
            )


# --- fitting ------------------------------------------------------------------------------------
def steady_mask(
    states: FloatArray, feature_names: Sequence[str], limits: SteadyLimits = SteadyLimits()
) -> npt.NDArray[np.bool_]:
    """States (n, F) that are steady enough for the baseline."""
    col = {n: i for i, n in enumerate(feature_names)}
    ok = np.ones(states.shape[0], dtype=bool)
    for name in ("p", "q", "r"):
        ok &= np.abs(states[:, col[name]]) <= limits.max_rate_radps
    for name in ("roll", "pitch"):
        ok &= np.abs(states[:, col[name]]) <= limits.max_tilt_rad
    ok &= np.abs(states[:, col["w"]]) <= limits.max_climb_mps
    return ok


def rotor_columns(feature_names: Sequence[str]) -> list[int]:
    cols = [i for i, n in enumerate(feature_names) if n.startswith("rotor")]
    if not cols:
        raise ModelError("no rotor channels (rotor1..rotorN) among the features")
    return cols


def flight_log_share(
    states: FloatArray,
    feature_names: Sequence[str],
    rotor_channel: str,
    pwm_min_us: float = DEFAULT_PWM_MIN_US,
    limits: SteadyLimits = SteadyLimits(),
) -> tuple[FloatArray, int] | None:
    """One flight's log share (R,) (median over its steady states) and the number of steady
    states, or ``None`` when the flight has too few steady states."""
    mask = steady_mask(states, feature_names, limits)
    rotor = states[mask][:, rotor_columns(feature_names)]
    rotor = rotor[np.all(np.isfinite(rotor), axis=1)]
    if rotor.shape[0] < limits.min_states:
        return None
    effort = rotor - pwm_min_us if rotor_channel == "pwm" else rotor
    return effort_log_share(effort), int(rotor.shape[0])


def rotor_log_effort(effort: ArrayT, floor: float = 1.0) -> ArrayT:
    """``log(max(effort, floor))``, element by element: a numpy array or a torch tensor in, the
    same kind out (only methods both have: ``training.model`` calls it on tensors)."""
    clipped: Any = effort.clip(min=floor)  # type: ignore[attr-defined]
    out: ArrayT = clipped.log() if hasattr(clipped, "log") else np.log(clipped)
    return out


def rotor_log_share(effort: ArrayT, floor: float = 1.0) -> ArrayT:
    """A rotor's log share of each state (..., R): its log effort less the mean over rotors (the
    last axis), so the shares' geometric mean is 1. The one formula, for numpy arrays (the
    calibration, the in-flight baseline) and torch tensors (the network's share channels)."""
    logs: Any = rotor_log_effort(effort, floor)
    out: ArrayT = logs - logs.mean(axis=-1, keepdims=True)
    return out


def effort_log_share(effort: FloatArray) -> FloatArray:
    """The log share (R,) of rotor efforts (n, R) of one flight's steady states: each state's
    ``rotor_log_share``, the median over states."""
    return np.asarray(np.median(rotor_log_share(effort), axis=0), dtype=np.float64)


def spin_component(deviation: npt.ArrayLike, rotation: npt.ArrayLike) -> float:
    """The part of a log-share deviation (R,) that follows the rotors' spin directions
    (``rotation``: +1 / -1 each, as ``monitor.pipeline.frames.Motor.rotation``): the mean over the rotors
    of one direction less the mean over the others. A yaw demand makes it, a CG shift does not on
    a frame whose spin directions alternate around it (quad-X, hexa-X); a blade-tip loss does,
    since it costs more torque than thrust."""
    d = np.asarray(deviation, dtype=np.float64)
    rot = np.asarray(rotation, dtype=np.float64)
    return float(d[rot > 0].mean() - d[rot < 0].mean())


def combine_log_shares(shares: Sequence[FloatArray]) -> tuple[FloatArray, FloatArray]:
    """Per-flight log shares (R,) to the baseline's log share (their median, mean 0 over rotors)
    and their spread (std over flights; zeros for one flight)."""
    stack = np.stack(shares)  # (flights, R)
    log_share = np.median(stack, axis=0)
    log_share -= log_share.mean()
    spread = stack.std(axis=0) if len(shares) > 1 else np.zeros(stack.shape[1])
    return log_share, spread


def fit_calibration(
    flights: Sequence[tuple[FloatArray, str]],
    feature_names: Sequence[str],
    frame: str,
    rotor_channel: str,
    pwm_min_us: float = DEFAULT_PWM_MIN_US,
    limits: SteadyLimits = SteadyLimits(),
) -> Calibration:
    """Combine healthy flights, each ``(states (n, F), source name)``, into one ``Calibration``."""
    shares: list[FloatArray] = []
    used: list[str] = []
    n_states = 0
    for states, source in flights:
        got = flight_log_share(states, feature_names, rotor_channel, pwm_min_us, limits)
        if got is None:
            log.warning("%s: fewer than %d steady states, not used", source, limits.min_states)
            continue
        shares.append(got[0])
        used.append(source)
        n_states += got[1]
    if not shares:
        raise FdiError("no flight had enough steady states to calibrate on")
    log_share, spread = combine_log_shares(shares)
    return Calibration(
        frame=frame,
        rotor_channel=rotor_channel,
        share=tuple(float(v) for v in np.exp(log_share)),
        pwm_min_us=pwm_min_us,
        n_flights=len(shares),
        n_states=n_states,
        flight_spread=tuple(float(v) for v in spread),
        sources=tuple(used),
    )


def calibrate_logs(
    paths: Sequence[str | Path],
    pwm_min_us: float | None = None,
    limits: SteadyLimits = SteadyLimits(),
    rotor_channel: str = "auto",
) -> Calibration:
    """Read healthy logs through the monitor pipeline and fit their baseline (``rotor_channel``
    "pwm" calibrates motor outputs even where the log has ESC RPM)."""
    from monitor.logs.readers import load_log
    from monitor.pipeline.config import PipelineConfig
    from monitor.pipeline.timeline import build_timeline

    if rotor_channel not in ("auto", "rpm", "pwm"):
        raise ConfigError(f"rotor_channel must be auto, rpm or pwm, got {rotor_channel!r}")
    cfg = PipelineConfig(rotor_channel=rotor_channel)  # type: ignore[arg-type]
    flights: list[tuple[FloatArray, str]] = []
    frame = channel = ""
    names: Sequence[str] = ()
    pwm_min = DEFAULT_PWM_MIN_US if pwm_min_us is None else pwm_min_us
    for path in paths:
        logdata = load_log(path)
        tl = build_timeline(logdata, cfg)
        tl_frame = tl.frame.name
        if frame and (tl_frame != frame or tl.rotor_channel != channel):
            raise FdiError(
                f"{path}: frame {tl_frame}/{tl.rotor_channel} differs from the first log's "
                f"{frame}/{channel}; calibrate one vehicle at a time"
            )
        frame, channel, names = tl_frame, str(tl.rotor_channel), tl.feature_names
        if pwm_min_us is None:
            pwm_min = pwm_min_param(ParamTimeline.from_log(logdata).initial, pwm_min)
        states = np.concatenate([np.asarray(s.states, dtype=np.float64) for s in tl.segments])
        flights.append((states, str(path)))
    return fit_calibration(flights, names, frame, channel, pwm_min, limits)


def main(argv: Sequence[str]) -> int:
    parser = argparse.ArgumentParser(
        prog="fdi-monitor calibrate",
        description="Learn a vehicle's healthy rotor baseline from one or more healthy flights.",
    )
    parser.add_argument("logs", nargs="+", help="healthy flight logs (.bin or .tlog)")
    parser.add_argument("--out", required=True, help="calibration YAML to write")
    parser.add_argument("--pwm-min-us", type=float, default=None, help="default: MOT_PWM_MIN")
    parser.add_argument(
        "--rotor-channel",
        choices=("auto", "rpm", "pwm"),
        default="auto",
        help="auto: ESC RPM where present, else motor outputs (as the model's pipeline)",
    )
    args = parser.parse_args(list(argv))
    cal = calibrate_logs(args.logs, pwm_min_us=args.pwm_min_us, rotor_channel=args.rotor_channel)
    cal.save(args.out)
    shares = " ".join(f"{s:.4f}" for s in cal.share)
    print(
        f"{args.out}: {cal.frame} {cal.rotor_channel}, {cal.n_flights} flight(s), "
        f"{cal.n_states} steady states, share {shares}"
    )
    return 0
