"""The evaluation engine shared by the live daemon and replay: samples in, evaluated states out.

``Engine.push(sample)`` feeds the streaming pipeline (``monitor.pipeline.window``, the training code path),
runs the model on every ``stride``-th new state, averages its estimates over the last
``decision.smooth_s`` seconds (``monitor.decision.SeverityFilter``) and runs the alert rule on that
average, which is what every output publishes. Whenever no state can be judged (no model fits the
stream, disarmed, on the ground, a stale or missing stream, the window still filling) the engine
makes an *invalid* update once per grid period of vehicle time, so the monitor reads UNKNOWN, never
healthy, and the average starts afresh.

A flight that leaves the model's noise domain (``monitor.model.noise``: a vehicle noisier than the
model's training flights) is judged for the rest of it by the models for noisy vehicles
(``noisy_models``: the daemon's ``model.noisy_models_dir``, the models trained on the realistic
simulator) where they serve the vehicle, and reads UNKNOWN where none does; once the flight ends
the vehicle's own models judge again.

In replay the engine may batch model calls (``batch`` > 1): evaluations queue in order and run
through the model in one call; the decisions are the same as one by one, since nothing the rule
decides feeds back into the pipeline.
"""

from __future__ import annotations

import logging
import math
import time
from collections import deque
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from monitor.decision import (
    AlertRule,
    DecisionConfig,
    MonitorState,
    RotorState,
    SeverityFilter,
    Transition,
    most_damaged_rotor,
)
from monitor.errors import FdiError, FrameError, ModelError
from monitor.logs.logdata import Sample
from monitor.model.baseline import (
    ABANDONED,
    LEARNING,
    READY,
    BaselineConfig,
    BaselineStore,
    InFlightBaseline,
)
from monitor.model.calibrate import Calibration
from monitor.model.infer import Model, Prediction
from monitor.model.noise import NoiseDomain, NoiseGate
from monitor.model.several import SeveralGate, reads_flight_baseline
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import (
    Frame,
    detect_frame,
    frame_by_name,
    frame_configured,
    position_permutation,
    same_geometry,
)
from monitor.pipeline.plausibility import InputCheck, PlausibilityConfig
from monitor.pipeline.resample import RotorChannel
from monitor.pipeline.timeline import (
    DEFAULT_PWM_MIN_US,
    MotorEpoch,
    is_servo_function,
    pwm_min_param,
    rotor_sources,
)
from monitor.pipeline.window import StreamingPipeline

log = logging.getLogger(__name__)

STATS_KEEP = 10_000  # inference times kept in EngineStats
CHANNEL_DECIDE_S = 1.0  # live: armed with rotors turning this long before the channel kind is set


@dataclass(frozen=True)
class Evaluation:
    """One evaluated state (valid or not): what the outputs publish."""

    t_s: float
    severity: tuple[float, ...] | None  # (R,) fractions; None when UNKNOWN
    interval: tuple[tuple[float, float], ...] | None  # (R, 2)
    rotor_states: tuple[RotorState, ...]
    monitor_state: MonitorState
    transitions: tuple[Transition, ...]
    monitor_changed: bool
    reason: str  # "ok", or why the monitor is UNKNOWN
    most_damaged: int  # 1-based, 0 for none
    inference_s: float = 0.0

    @property
    def reported_states(self) -> list[str]:
        """Per-rotor names as published: a rotor that would read HEALTHY reads UNKNOWN while the
        monitor is UNKNOWN (missing data never reads healthy); SUSPECT / FAULT stay."""
        unknown = self.monitor_state is MonitorState.UNKNOWN
        return [
            "UNKNOWN" if unknown and s is RotorState.HEALTHY else s.name for s in self.rotor_states
        ]

    def to_json(self) -> dict[str, object]:
        return {
            "t_s": round(self.t_s, 4),
            "severity": None if self.severity is None else [round(s, 5) for s in self.severity],
            "interval": None
            if self.interval is None
            else [[round(lo, 5), round(hi, 5)] for lo, hi in self.interval],
            "rotor_states": self.reported_states,
            "monitor_state": self.monitor_state.name,
            "reason": self.reason,
        }


NOISY_KEEP = 1000  # flights handed to the models for noisy vehicles, the latest kept

ModelPicker = Callable[[Frame, RotorChannel], Model]
InFlightPicker = Callable[[Frame, RotorChannel], "Model | None"]


class ModelSet(Protocol):
    """The models of one kind of vehicle (``monitor.model.infer.ShippedModels``): the vehicle's,
    the one for after the in-flight baseline and the one for several damaged rotors."""

    def __call__(self, frame: Frame, channel: RotorChannel) -> Model: ...

    def in_flight(self, frame: Frame, channel: RotorChannel) -> Model | None: ...

    def several(self, frame: Frame, channel: RotorChannel) -> Model | None: ...


# what the model set judging a flight holds; swapped whole when a noisy flight changes the set
_SET_STATE = (
    "model",
    "after_model",
    "baseline",
    "store",
    "several_model",
    "several",
    "model_calibration",
    "_vehicle_model_calibration",
    "model_order",
    "_in_cols",
    "_out_cols",
)


@dataclass
class _Pending:
    t_s: float
    window: npt.NDArray[np.float32] | None  # (T, F)
    reason: str


@dataclass
class EngineStats:
    states: int = 0
    evaluations: int = 0
    valid: int = 0
    unknown: int = 0
    # the latest model-call times per evaluation (bounded: a live daemon runs for weeks)
    inference_s: deque[float] = field(default_factory=lambda: deque(maxlen=STATS_KEEP))


class Engine:
    """Samples -> pipeline -> model -> alert rule. ``on_eval`` receives every Evaluation."""

    def __init__(
        self,
        decision: DecisionConfig,
        picker: ModelPicker,
        on_eval: Callable[[Evaluation], None],
        *,
        stride: int = 1,
        batch: int = 1,
        rotor_count: int = 6,
        stale_s: float = 1.0,
        live_detect: bool = True,
        calibration: Calibration | None = None,
        in_flight_baseline: BaselineConfig | None = None,
        in_flight_picker: InFlightPicker | None = None,
        several_picker: InFlightPicker | None = None,
        plausibility: PlausibilityConfig | None = None,
        noisy_models: ModelSet | None = None,
    ) -> None:
        # per-channel input checks (monitor.pipeline.plausibility): an implausible input makes
        # the state UNKNOWN with its reason; built with the pipeline in configure()
        self.plausibility = plausibility or PlausibilityConfig()
        self.check: InputCheck | None = None
        # a window noisier than the model's training flights: UNKNOWN (monitor.model.noise)
        self.noise: NoiseDomain | None = None
        # the models for a flight out of that domain (None: it reads UNKNOWN); while they judge,
        # the vehicle's own set waits in _primary until the flight ends
        self.noisy_models = noisy_models
        self._primary: dict[str, Any] | None = None
        self._noisy_refused = ""  # why the noisy set cannot judge this stream, once tried
        # (t_s, model): each flight handed over, the latest kept (a live daemon runs for weeks)
        self.noisy_from: deque[tuple[float, Model]] = deque(maxlen=NOISY_KEEP)
        self.config_decision = decision  # as configured; decision_cfg: as used (for_model)
        self.decision_cfg = decision
        self.baseline_cfg = in_flight_baseline or BaselineConfig()
        self.in_flight_picker = in_flight_picker
        # the flight's own baseline (monitor.model.baseline), when enabled: once learnt and until
        # the flight ends it replaces model_calibration, and the model for after it the model
        self.baseline: InFlightBaseline | None = None
        self.store: BaselineStore | None = None  # the vehicle's earlier flights' baselines
        self.after_model: Model | None = None
        self.several_picker = several_picker  # several damaged rotors: monitor.model.several
        self.several_model: Model | None = None
        self.several: SeveralGate | None = None
        self.picker = picker
        self.calibration = calibration  # the vehicle's, in its own motor numbering
        self.on_eval = on_eval
        self.stride, self.batch = stride, max(1, batch)
        self.stale_s, self.live_detect = stale_s, live_detect
        self.rule = AlertRule(decision, rotor_count)
        self.smoother = SeverityFilter(decision.smooth_s)  # what the rule and the pilot see
        self.rotor_count = rotor_count
        self.model: Model | None = None
        self.model_calibration: Calibration | None = None  # self.calibration in model order
        self._vehicle_model_calibration: Calibration | None = None  # the same, kept for resets
        self.pipe: StreamingPipeline | None = None
        self.domain_error = ""  # set when no model fits the stream: UNKNOWN for good
        self.frame: Frame | None = None
        self.channel: RotorChannel | None = None
        # a model of another numbering, by motor position (monitor.pipeline.frames.position_permutation):
        # the window's feature columns in model order, and the model's rotors in vehicle order
        self.model_order: tuple[int, ...] | None = None  # model rotor k -> vehicle motor
        self._in_cols: npt.NDArray[np.intp] | None = None  # (F,)
        self._out_cols: npt.NDArray[np.intp] | None = None  # (R,)
        self._period_s = 0.1
        self._since_eval = 0
        self._last_eval_t = -math.inf
        self._now = -math.inf
        self._pending: list[_Pending] = []
        self._held_severity: tuple[float, ...] | None = None
        self.stats = EngineStats()
        # replay: (from, to, reason) spans of the log in which a motor is on no output channel
        self._undriven: list[tuple[float, float, str]] = []
        self.params: dict[str, float] = {}  # live: FRAME_CLASS, FRAME_TYPE, SERVOn_FUNCTION
        self._init_live_detection()

    def _init_live_detection(self) -> None:
        """Live: what frame and rotor channel detection has seen so far."""
        self._backlog: deque[Sample] = deque(maxlen=4000)
        self._spin_since: float | None = None
        self._esc_last: dict[str, tuple[float, float]] = {}
        self._armed = False
        self._mav_type: int | None = None  # the HEARTBEAT's MAV_TYPE

    # -- set-up --------------------------------------------------------------------------
    def configure(
        self,
        frame: Frame,
        channel: RotorChannel,
        make_pipe: Callable[[PipelineConfig], StreamingPipeline] | None = None,
    ) -> None:
        """Fix frame and rotor channel kind, pick the model, build the pipeline at its rate and
        window (``make_pipe``; live: motors 1..N on outputs 1..N)."""
        self.frame, self.channel = frame, channel

        def live_pipe(pcfg: PipelineConfig) -> StreamingPipeline:
            sources, notes = rotor_sources(frame, channel, self.params)
            for note in notes:
                log.info("%s", note)
            return StreamingPipeline(frame, channel, pcfg, sources=sources)

        build = make_pipe or live_pipe
        self.model_order = self._in_cols = self._out_cols = None
        try:
            model, model_frame, order, model_cal, pipe = self._model_and_pipe(frame, channel, build)
        except FdiError as exc:
            self._configure_out_of_domain(exc, build)
            return
        self._use_decision(model)
        if model.meta.rotor_count != self.rotor_count:
            self.rotor_count = model.meta.rotor_count
            self.rule = AlertRule(self.decision_cfg, self.rotor_count)
        self.model, self.pipe, self.domain_error = model, pipe, ""
        self.check = self._make_check(pipe, model)
        self.noise = self._noise_domain(
            NoiseGate.for_model(model.meta, self.plausibility.noise_margin), pipe
        )
        self._primary, self._noisy_refused = None, ""
        self._models_beside(model, model_frame, channel, pipe, model_cal)
        self._period_s = 1.0 / pipe.cfg.rate_hz
        if order is not None:
            self._use_order(order, pipe.feature_names)
            log.warning(
                "frame %s served by the %s model through motor positions: model rotors 1..%d "
                "read vehicle motors %s; alerts name the vehicle's own motor numbers",
                frame.name,
                model_frame.name,
                len(order),
                ",".join(map(str, order)),
            )
        self._log_model(model, model_cal)
        self._drain_backlog()

    def _models_beside(
        self,
        model: Model,
        model_frame: Frame,
        channel: RotorChannel,
        pipe: StreamingPipeline,
        model_cal: Calibration | None,
        models: ModelSet | None = None,
    ) -> None:
        """What judges with ``model`` (the vehicle's, or one of ``models``, the models for noisy
        vehicles): its reference, the in-flight baseline and the model for after it, the model
        for several damaged rotors; the averages start afresh."""
        self.baseline = self.after_model = None
        model_cal = self._reference(model, channel, model_cal)
        self.model_calibration = self._vehicle_model_calibration = model_cal
        in_flight = models.in_flight if models is not None else None
        several = models.several if models is not None else None
        if self.baseline_cfg.active(channel):
            self._start_baseline(model, model_frame, channel, pipe, model_cal, in_flight)
        self.several_model = self._pick_several(model, model_frame, channel, pipe, several)
        self.several = (
            SeveralGate(self.several_model.meta.several_level or 1.0, self.decision_cfg.smooth_s)
            if self.several_model is not None
            else None
        )
        self._reset_smoothing()

    def _model_and_pipe(
        self,
        frame: Frame,
        channel: RotorChannel,
        build: Callable[[PipelineConfig], StreamingPipeline],
    ) -> tuple[Model, Frame, tuple[int, ...] | None, Calibration | None, StreamingPipeline]:
        """The model for the vehicle, the frame it was trained on, the motor order that maps
        them, the calibration in model order and the pipeline at the model's rate and window;
        ``FdiError`` when no model can judge this stream."""
        model, model_frame, order, model_cal = self._checked_model(frame, channel)
        pipe = build(PipelineConfig(rate_hz=model.meta.rate_hz, window=model.meta.window))
        model.check_compatible(model_frame.name, channel, pipe.cfg.rate_hz, pipe.feature_names)
        return model, model_frame, order, model_cal, pipe

    def _checked_model(
        self, frame: Frame, channel: RotorChannel, picker: ModelPicker | None = None
    ) -> tuple[Model, Frame, tuple[int, ...] | None, Calibration | None]:
        """The model of ``picker`` (the vehicle's by default) that judges the vehicle itself (not
        only after the in-flight baseline), the frame it was trained on, the motor order and the
        vehicle's calibration in model order, checked against the model; ``FdiError`` where
        none fits."""
        model, model_frame, order = self._pick(frame, channel, picker)
        if model.meta.after_in_flight_baseline:
            raise ModelError(
                f"model {model.meta.name} ({model.path.name}) judges windows calibrated by "
                "the in-flight baseline only: give it as model.in_flight_path, with "
                "in_flight_baseline.enabled"
            )
        model_cal = self._calibration_for(frame, channel, model_frame, order)
        model.check_calibration(model_cal)
        return model, model_frame, order, model_cal

    def _configure_out_of_domain(
        self, exc: FdiError, build: Callable[[PipelineConfig], StreamingPipeline]
    ) -> None:
        """No model fits: UNKNOWN for good, with the reason, on a default pipeline."""
        self.domain_error = f"out of domain: {exc}"
        log.error("%s; the monitor stays UNKNOWN", self.domain_error)
        self.model = self.model_calibration = self.several_model = self.several = None
        self.noise = None
        self.pipe = build(PipelineConfig())
        self._period_s = 1.0 / self.pipe.cfg.rate_hz
        self._drain_backlog()

    def _reference(
        self, model: Model, channel: RotorChannel, model_cal: Calibration | None
    ) -> Calibration | None:
        """The calibration the flight is judged against: the airframe's, else (with the in-flight
        baseline's store) the median baseline of the vehicle's earlier flights, else none."""
        self.store = None
        if self.baseline_cfg.active(channel) and self.baseline_cfg.store:
            self.store = BaselineStore(self.baseline_cfg.store)
            if model_cal is None:  # the vehicle's earlier flights are its reference
                model_cal = self.store.reference(model.meta.frame, str(channel))
                if model_cal is not None:
                    log.info("reference: %s", model_cal.sources[0])
        return model_cal

    def _start_baseline(
        self,
        model: Model,
        model_frame: Frame,
        channel: RotorChannel,
        pipe: StreamingPipeline,
        model_cal: Calibration | None,
        picker: InFlightPicker | None = None,
    ) -> None:
        """The in-flight baseline and the model (of ``picker``; the vehicle's set by default)
        that judges once it is learnt."""
        self.after_model = self._pick_after(model, model_frame, channel, pipe, picker)
        pwm_min = (
            model_cal.pwm_min_us
            if model_cal is not None
            else pwm_min_param(self.params, DEFAULT_PWM_MIN_US)
        )
        names = list(pipe.feature_names)
        cfg = self.baseline_cfg.for_after_model(self.after_model)
        self.baseline = InFlightBaseline(
            cfg,
            model.meta.frame,
            str(channel),
            names,
            [names.index(f"rotor{k + 1}") for k in range(model.meta.rotor_count)],
            pipe.cfg.rate_hz,
            pwm_min,
        )
        self.baseline.referenced = model_cal is not None
        log.info(
            "in-flight baseline on: learnt from the first %d steady states of each flight "
            "while every rotor reads below %.1f %% (%s)",
            cfg.steady_states,
            100 * self.baseline.limit,
            "calibrated by the reference" if model_cal is not None else "no reference",
        )

    def _log_model(self, model: Model, model_cal: Calibration | None) -> None:
        log.info(
            "model %s %s (%s, %s) at %g Hz, window %d",
            model.meta.name,
            model.meta.version,
            model.meta.frame,
            model.meta.rotor_channel,
            model.meta.rate_hz,
            model.meta.window,
        )
        if model_cal is None and model.meta.rotor_channel == "pwm":
            log.warning(
                "no airframe calibration: a motor-output model reads an airframe it has not "
                "trained on less well, and raises more false alarms on it (models/README.md, "
                "unseen airframes); calibrate from a healthy flight: fdi-monitor calibrate "
                "HEALTHY.bin --out airframe.yaml, then --calibration airframe.yaml"
            )
        gain = model.response_gain(model_cal)
        if gain is not None:  # in model rotor order: say it in the model's numbering
            log.info(
                "calibrated: damage-response factors %s (model rotors 1..%d; severity / factor)",
                " ".join(f"{g:.3f}" for g in gain),
                len(gain),
            )

    def has_model(self, frame: Frame, channel: RotorChannel) -> bool:
        """Whether a model serves (frame, channel): a vehicle with ESC rpm and no rpm model for
        its frame is read from its motor outputs where a model serves those (a motor-output model
        given with ``--model`` included)."""
        try:
            model, _, _ = self._pick(frame, channel)
        except FdiError:
            return False
        return model.meta.rotor_channel == channel

    def _pick(
        self, frame: Frame, channel: RotorChannel, picker: ModelPicker | None = None
    ) -> tuple[Model, Frame, tuple[int, ...] | None]:
        """The model of ``picker`` (the vehicle's: ``self.picker``) for (frame, channel) and the
        frame it was trained on; failing one for the vehicle's own frame, one trained on a frame
        of the same geometry and spins, with the explicit permutation by motor position that
        maps it (``None`` where none is needed)."""
        pick = picker or self.picker
        try:
            model = pick(frame, channel)
        except FdiError as first:
            for other, order in same_geometry(frame):
                try:
                    return pick(other, channel), other, order
                except FdiError:
                    continue
            raise first from None
        if model.meta.frame != frame.name:  # --model trained on another numbering
            try:
                other = frame_by_name(model.meta.frame)
            except FdiError:
                return model, frame, None  # check_compatible names the mismatch
            by_position = position_permutation(frame, other)
            if by_position is not None:
                return model, other, by_position
        return model, frame, None

    def _pick_after(
        self,
        model: Model,
        model_frame: Frame,
        channel: RotorChannel,
        pipe: StreamingPipeline,
        picker: InFlightPicker | None = None,
    ) -> Model | None:
        """The model for after the in-flight baseline is learnt, checked against the stream and
        the model; without one (or with one that does not fit, logged) the model goes on."""
        after = self._pick_beside(
            picker or self.in_flight_picker,
            _trained_after_baseline,
            ("after the in-flight baseline", "judges throughout"),
            model,
            model_frame,
            channel,
            pipe,
        )
        if after is not None:
            log.info(
                "after the in-flight baseline is learnt: model %s %s (%s)",
                after.meta.name,
                after.meta.version,
                after.path.name,
            )
        return after

    def _pick_several(
        self,
        model: Model,
        model_frame: Frame,
        channel: RotorChannel,
        pipe: StreamingPipeline,
        picker: InFlightPicker | None = None,
    ) -> Model | None:
        """The model for several damaged rotors beside ``model``, checked against the stream and
        the model; without one (or with one that does not fit, logged) ``model`` judges alone."""
        several = self._pick_beside(
            picker or self.several_picker,
            _for_several_rotors,
            ("several damaged rotors", "judges alone"),
            model,
            model_frame,
            channel,
            pipe,
        )
        if several is not None:
            log.info(
                "beside it, for several damaged rotors: model %s %s (%s), "
                "at two rotors of %.3g or more",
                several.meta.name,
                several.meta.version,
                several.path.name,
                several.meta.several_level,
            )
        return several

    @staticmethod
    def _pick_beside(
        picker: InFlightPicker | None,
        check_role: Callable[[Model], None],
        words: tuple[str, str],
        model: Model,
        model_frame: Frame,
        channel: RotorChannel,
        pipe: StreamingPipeline,
    ) -> Model | None:
        """A model of ``picker`` beside ``model``: its role checked (``check_role`` raises), then
        its fit to the stream and the model; none, or one refused (logged with ``words``: what
        it is for, and what ``model`` does without it), is None."""
        if picker is None:
            return None
        try:
            beside = picker(model_frame, channel)
            if beside is None:
                return None
            check_role(beside)
            _check_beside(beside, model, model_frame, channel, pipe)
        except FdiError as exc:
            log.error("no model for %s: %s; %s %s", words[0], exc, model.meta.name, words[1])
            return None
        return beside

    def _calibration_for(
        self,
        frame: Frame,
        channel: RotorChannel,
        model_frame: Frame,
        order: tuple[int, ...] | None,
    ) -> Calibration | None:
        """The vehicle's calibration as the model reads it: checked against the vehicle, then,
        for a model of another numbering, its rotors put in the model's order."""
        cal = self.calibration
        if cal is None:
            return None
        cal.check(frame.name, channel)
        return cal if order is None else cal.in_model_order(order, model_frame.name)

    def _use_order(self, order: tuple[int, ...], names: tuple[str, ...] | list[str]) -> None:
        names = list(names)
        cols = np.arange(len(names), dtype=np.intp)
        for k, motor in enumerate(order):
            cols[names.index(f"rotor{k + 1}")] = names.index(f"rotor{motor}")
        self.model_order = order
        self._in_cols = cols
        self._out_cols = np.array([order.index(m + 1) for m in range(len(order))], dtype=np.intp)

    def _make_check(
        self, pipe: StreamingPipeline, model: Model, keep_all: bool = False
    ) -> InputCheck:
        k = model.meta.rotor_index[0]
        return InputCheck(
            pipe.plan.rotor_sources,
            pipe.rotor_channel,
            self.plausibility,
            params=self.params,
            norm=(model.meta.norm_offset[k], model.meta.norm_scale[k]),
            window_s=pipe.cfg.window / pipe.cfg.rate_hz,
            max_gap_s=pipe.cfg.max_gap_s,
            spin=pipe.plan.spin_threshold,
            armed_at_start=pipe.plan.armed_at_start,
            keep_all=keep_all,
        )

    def _noise_domain(self, gate: NoiseGate | None, pipe: StreamingPipeline) -> NoiseDomain | None:
        """The flight's noise domain for ``gate`` (None: no check), one window every ``stride``
        states of ``pipe``."""
        if gate is None:
            return None
        return NoiseDomain(gate, self.plausibility.noise_s, self.stride / pipe.cfg.rate_hz)

    def check_log(self, samples: Iterable[Sample]) -> None:
        """Batch: the input checks over all the log's samples before its windows (``reason_at``
        uses the samples up to each state only, as in the streaming path)."""
        if self.pipe is not None and self.model is not None:
            check = self._make_check(self.pipe, self.model, keep_all=True)
            for s in samples:
                check.push(s)
            self.check = check

    def note_input(self, t_s: float, key: str, reason: str) -> None:
        """An event that makes the inputs implausible for a window span (a vehicle reboot)."""
        if self.check is not None:
            self.check.note(t_s, key, reason)

    def _drain_backlog(self) -> None:
        backlog, self._backlog = list(self._backlog), deque(maxlen=1)
        for s in backlog:
            self._feed(s)

    def reconfigure(self, decision: DecisionConfig, stride: int, stale_s: float) -> None:
        self.config_decision, self.stride, self.stale_s = decision, stride, stale_s
        self.decision_cfg = decision
        if self.model is not None:
            self._use_decision(self.model)
        if self.noise is not None and self.pipe is not None:  # a window per new stride
            self.noise = self._noise_domain(self.noise.gate, self.pipe)
        self.rule.reconfigure(self.decision_cfg)
        self._resmooth(self.decision_cfg.smooth_s)

    def _use_decision(self, model: Model) -> None:
        """The alert rule and smoothing for ``model``: the config's, with the levels its card
        names (``DecisionConfig.for_model``); rotor states are kept, dwell timers restart."""
        cfg = self.config_decision.for_model(model.meta.alert_levels)
        if cfg == self.decision_cfg:
            return
        log.info(
            "%s: alert levels of its card (warning %.3g, critical %.3g, averaged over %g s)",
            model.meta.name,
            cfg.warning_severity,
            cfg.critical_severity,
            cfg.smooth_s,
        )
        self.decision_cfg = cfg
        self.rule.reconfigure(cfg)
        self._resmooth(cfg.smooth_s)

    def _resmooth(self, smooth_s: float) -> None:
        self.smoother = SeverityFilter(smooth_s)
        if self.several is not None:
            self.several.resmooth(smooth_s)

    def _reset_smoothing(self) -> None:
        self.smoother.reset()
        if self.several is not None:
            self.several.reset()

    @property
    def baseline_state(self) -> int:
        """``fdi_in_flight_baseline_state``: -1 off, 0 learning, 1 learnt, 2 abandoned."""
        if self.baseline is None:
            return -1
        return {LEARNING: 0, READY: 1, ABANDONED: 2}[self.baseline.state]

    @property
    def several_state(self) -> int:
        """``fdi_several_rotors_state``: -1 no model for several damaged rotors, 0 beside the
        vehicle's model, 1 publishing."""
        if self.several is None:
            return -1
        return int(self.several.open)

    @property
    def window_fill(self) -> float:
        if self.pipe is None:
            return 0.0
        return min(1.0, self.pipe.states_available / self.pipe.cfg.window)

    # -- input ---------------------------------------------------------------------------
    def push(self, sample: Sample) -> None:
        if self.pipe is not None:
            self._feed(sample)
            return
        if self.live_detect and not self.domain_error:
            self._detect(sample)
            if self.pipe is not None:
                self._feed(sample)
                return
            self._backlog.append(sample)
        why = self.domain_error or "waiting for the vehicle type and rotor data"
        self._tick(sample.t_s, why)

    def push_window(self, t_s: float, window: npt.NDArray[np.float32]) -> None:
        """A (T, F) window ending at ``t_s`` from the batch path (replay at full speed)."""
        self._queue(t_s, window, "ok")

    def push_unknown(self, t_s: float, reason: str) -> None:
        """An invalid update at ``t_s`` from the batch path."""
        self._queue(t_s, None, reason)

    def set_param(self, name: str, value: float) -> None:
        """A live parameter value (PARAM_VALUE). A SERVOn_FUNCTION that moves a motor to another
        output once the pipeline runs changes the motor map from now: the pipeline starts again
        with the new map (the states so far are the old map's; none mixes the two)."""
        old = self.params.get(name)
        self.params[name] = value
        pipe, frame, channel = self.pipe, self.frame, self.channel
        if old == value or not is_servo_function(name) or pipe is None or self.domain_error:
            return
        if frame is None or channel is None:
            return
        sources, _ = rotor_sources(frame, channel, self.params)
        if sources == pipe.rotor_sources:
            return
        log.warning(
            "%s = %g: the motor map changes (rotors read %s from now on)",
            name,
            value,
            ", ".join(f for _, f in sources),
        )
        self.pipe = StreamingPipeline(
            frame, channel, pipe.cfg, sources=sources, armed_at_start=pipe.armed
        )
        self._reset_smoothing()

    def set_motor_epochs(self, epochs: Sequence[MotorEpoch]) -> bool:
        """Judge only while every motor is on an output channel: in an epoch where SERVOn_FUNCTION
        puts a motor on none (``monitor.pipeline.timeline.unmapped_motors``), every evaluation is
        UNKNOWN with that reason; the states before it are judged. False, and the monitor out of
        domain for good, when no epoch drives every motor. Replay only: a log holds all its
        parameters, while a live link may have lost some PARAM_VALUEs."""
        spans: list[tuple[float, float, str]] = []
        for e, nxt in zip(epochs, [*epochs[1:], None], strict=True):
            if e.unmapped:
                end = math.inf if nxt is None else nxt.t_start_s
                since = "" if math.isinf(e.t_start_s) else f" from {e.t_start_s:.1f} s"
                spans.append((e.t_start_s, end, _undriven_reason(e.unmapped, since)))
        if epochs and len(spans) == len(epochs):
            self.set_out_of_domain(_undriven_reason(epochs[0].unmapped, ""))
            return False
        self._undriven = spans
        for _, _, why in spans:
            log.warning("%s", why)
        return True

    def set_out_of_domain(self, reason: str) -> None:
        """No model can judge this stream (e.g. an unsupported frame): UNKNOWN throughout."""
        self.domain_error = f"out of domain: {reason}"
        log.error("%s; the monitor stays UNKNOWN", self.domain_error)

    def _feed(self, sample: Sample) -> None:
        assert self.pipe is not None
        if self.check is not None:
            self.check.push(sample)
        new = self.pipe.push(sample)
        t = sample.t_s
        if new:
            self.stats.states += new
            self._since_eval += new
            if self._since_eval >= self.stride:
                self._since_eval = 0
                t_end = self.pipe.last_state_t_s
                t_state = t if t_end is None else t_end
                if self.domain_error:
                    self._queue(t_state, None, self.domain_error)
                    return
                win = self.pipe.window()
                stale = self.pipe.stale_streams(t_state)
                if stale:
                    self._queue(t_state, None, "stale: " + ",".join(stale))
                elif win is None:
                    held = self.pipe.states_available
                    self._queue(t_state, None, f"window filling {held}/{self.pipe.cfg.window}")
                else:
                    self._queue(t_state, win, "ok")
                return
        self._tick(t, None)

    def _tick(self, t: float, reason: str | None) -> None:
        """No state for a while in vehicle time: an invalid update every grid period."""
        self._now = max(self._now, t)
        if t - self._last_eval_t < max(self._period_s, self.stale_s):
            return
        if reason is None:
            if self.domain_error:
                reason = self.domain_error
            else:
                assert self.pipe is not None
                stale = self.pipe.stale_streams(t)
                why = self.pipe.reason
                reason = ("stale: " + ",".join(stale)) if stale else f"no state ({why})"
        self._queue(t, None, reason)

    def tick_wall(self, reason: str) -> None:
        """The link is down (wall clock): UNKNOWN now, at the last vehicle time."""
        t = self._now if math.isfinite(self._now) else 0.0
        self._queue(t, None, reason, force=True)

    def _detect(self, s: Sample) -> None:
        """Live: frame from the heartbeat; rotor channel once armed with rotors turning."""
        if s.stream == "vehicle" and self.frame is None:
            self._mav_type = int(s.values["mav_type"])
            try:
                self.frame = detect_frame(self.params, (), self._mav_type)
                log.info("vehicle type %s (from HEARTBEAT)", self.frame.name)
            except FrameError as exc:
                self.domain_error = f"out of domain: {exc}"
                log.error("%s; the monitor stays UNKNOWN", self.domain_error)
                self.frame = None
        elif s.stream == "armed":
            self._armed = s.values.get("armed", 0.0) > 0.5
            if not self._armed:
                self._spin_since = None
        elif s.stream.startswith("esc"):
            self._esc_last[s.stream] = (s.t_s, s.values.get("rpm", 0.0))
        elif s.stream == "motors" and self.frame is not None and self._armed:
            n = self.frame.rotor_count
            outs = [s.values.get(f"c{k}", 0.0) for k in range(1, n + 1)]
            if sum(outs) / n > PipelineConfig().spin_pwm_us:
                self._spin_since = s.t_s if self._spin_since is None else self._spin_since
            else:
                self._spin_since = None
            if self._spin_since is not None and s.t_s - self._spin_since >= CHANNEL_DECIDE_S:
                rpm_ok = all(
                    (e := self._esc_last.get(f"esc{k}")) is not None
                    and s.t_s - e[0] < 1.0
                    and e[1] > 0
                    for k in range(1, n + 1)
                )
                channel: RotorChannel = "rpm" if rpm_ok else "pwm"
                if not rpm_ok:
                    log.warning("no ESC RPM: using motor outputs")
                try:
                    frame = detect_frame(self.params, (), self._mav_type)
                except FrameError as exc:
                    self.set_out_of_domain(str(exc))
                    return
                if frame_configured(self.params, ()):
                    src = "FRAME_CLASS / FRAME_TYPE" if "FRAME_CLASS" in self.params else "FRAME"
                    log.info("vehicle frame %s (from %s)", frame.name, src)
                else:
                    log.warning(
                        "no FRAME_CLASS / FRAME_TYPE from the vehicle: assuming %s from its "
                        "HEARTBEAT type, motors on outputs 1..%d",
                        frame.name,
                        frame.rotor_count,
                    )
                if channel == "rpm" and not self.has_model(frame, "rpm"):
                    if self.has_model(frame, "pwm"):
                        log.warning(
                            "no ESC rpm model for frame %s: using motor outputs", frame.name
                        )
                        channel = "pwm"
                self.configure(frame, channel)

    # -- evaluation ----------------------------------------------------------------------
    def _undriven_at(self, t: float) -> str:
        return next((why for a, b, why in self._undriven if a <= t < b), "")

    def _queue(
        self, t: float, win: npt.NDArray[np.float32] | None, reason: str, force: bool = False
    ) -> None:
        if not force and t <= self._last_eval_t:
            return
        if win is None and reason.startswith("no state") and self._pending:
            self.flush()  # the flight ends here: the windows before are judged as of its end
        undriven = self._undriven_at(t) if self._undriven else ""
        if undriven:
            win, reason = None, undriven
        if not undriven and self.check is not None and not self.domain_error and not force:
            why = self.check.reason_at(t)
            if why:
                win, reason = None, why
        if (
            win is not None
            and self.noise is not None
            and self.plausibility.enabled
            and self._primary is None
        ):
            why = self.noise.reason(win)
            if why and not (self.noise.latched and self._judge_noisy(t, why)):
                win, reason = None, why
        self._last_eval_t = max(self._last_eval_t, t)
        self._now = max(self._now, t)
        self._pending.append(_Pending(t, win, reason))
        n_win = sum(p.window is not None for p in self._pending)
        if n_win >= self.batch or (win is None and n_win == 0) or self.batch == 1:
            self.flush()

    def _predict(
        self, x: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """Windows (B, T, F) in model order -> (severity, lo, hi), rotors in vehicle order."""
        assert self.model is not None
        model = self.model
        if (
            self.after_model is not None
            and self.baseline is not None
            and self.baseline.state == READY
        ):
            model = self.after_model
        return self._in_vehicle_order(model.predict(x, calibration=self.model_calibration))

    def _in_vehicle_order(
        self, pred: Prediction
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """(severity, lo, hi) of a prediction, rotors back in vehicle motor numbers."""
        sev, lo, hi = pred.severity, pred.lo, pred.hi
        if self._out_cols is not None:
            sev, lo, hi = sev[:, self._out_cols], lo[:, self._out_cols], hi[:, self._out_cols]
        return np.array(sev), np.array(lo), np.array(hi)

    def _log_gate(self, t_s: float, opened: bool) -> None:
        """Which model publishes from ``t_s`` on: logged where the gate opens or closes."""
        if self.model is None or self.several_model is None:
            return
        if opened:
            who, why = self.several_model.meta.name, "two or more rotors read damaged"
        else:
            who, why = self.model.meta.name, "fewer than two rotors read damaged"
        log.info("t = %.1f s: %s publishes (%s)", t_s, who, why)

    def _predict_several(
        self, x: npt.NDArray[np.float32]
    ) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.float32], npt.NDArray[np.float32]]:
        """The several-rotor model's (severity, lo, hi) of windows in model order, rotors in
        vehicle order. It reads the calibration the model beside it reads where that model judges
        the whole flight itself (no model for after the in-flight baseline: the flight's own
        baseline, once learnt, calibrates both); else the vehicle's, never the in-flight
        baseline's (``monitor.model.several.reads_flight_baseline``)."""
        assert self.several_model is not None
        cal = (
            self.model_calibration
            if reads_flight_baseline(self.after_model)
            else self._vehicle_model_calibration
        )
        return self._in_vehicle_order(self.several_model.predict(x, calibration=cal))

    def _judge_noisy(self, t_s: float, why: str) -> bool:
        """The flight left the model's noise domain (``why``): the models for noisy vehicles
        judge the rest of it, from this window on (True), where one serves the stream; else
        (False, logged once) the flight reads UNKNOWN."""
        if self.noisy_models is None or self._noisy_refused:
            return False
        frame, channel, pipe = self.frame, self.channel, self.pipe
        assert frame is not None and channel is not None and pipe is not None
        try:
            model, model_frame, order, model_cal = self._checked_model(
                frame, channel, self.noisy_models
            )
            model.check_compatible(model_frame.name, channel, pipe.cfg.rate_hz, pipe.feature_names)
            if (model.meta.window, model.meta.rotor_count) != (pipe.cfg.window, self.rotor_count):
                raise ModelError(
                    f"model {model.meta.name}: window or rotors differ from the stream's"
                )
        except FdiError as exc:
            self._noisy_refused = str(exc)
            log.error("no model for noisy vehicles: %s; the flight reads UNKNOWN", exc)
            return False
        self.flush()  # the windows queued before this one: the vehicle's own set's
        self._primary = {name: getattr(self, name) for name in _SET_STATE}
        self.model_order = self._in_cols = self._out_cols = None
        if order is not None:
            self._use_order(order, pipe.feature_names)
        self.model = model
        self._use_decision(model)
        self._models_beside(model, model_frame, channel, pipe, model_cal, self.noisy_models)
        self.noisy_from.append((t_s, model))
        log.warning(
            "t = %.1f s: %s; the flight is judged by %s %s (%s), a model for noisy vehicles, "
            "until it ends",
            t_s,
            why,
            model.meta.name,
            model.meta.version,
            model.path,
        )
        return True

    @property
    def noisy(self) -> bool:
        """The models for noisy vehicles judge this flight."""
        return self._primary is not None

    @property
    def own_model(self) -> Model | None:
        """The vehicle's own model, whichever set judges the flight now."""
        return self.model if self._primary is None else self._primary["model"]

    def _end_flight(self) -> None:
        """Disarmed, landed or a gap: the flight's baseline and noise are forgotten, and the
        vehicle's own models judge the next flight."""
        if self.noise is not None:
            self.noise.reset()
        if self._primary is not None:
            for name, value in self._primary.items():
                setattr(self, name, value)
            self._primary = None
            assert self.model is not None
            self._use_decision(self.model)
            self._reset_smoothing()
            log.info("the flight ended: %s judges the next one", self.model.meta.name)
        if self.baseline is not None and (self.baseline.state != LEARNING or self.baseline.learnt):
            self.baseline.reset()
            self.model_calibration = self._vehicle_model_calibration

    def flush(self) -> None:
        pending, self._pending = self._pending, []
        if not pending:
            return
        wins = [p.window for p in pending if p.window is not None]
        sev = lo = hi = x = several = None
        per_eval_s = 0.0
        if wins and self.model is not None:
            x = np.stack(wins)  # (B, T, F), rotors in vehicle order
            t0 = time.perf_counter()
            if self._in_cols is not None:
                x = x[:, :, self._in_cols]  # rotor columns in model order
            sev, lo, hi = self._predict(x)
            if self.several is not None:
                several = self._predict_several(x)
            per_eval_s = (time.perf_counter() - t0) / len(wins)
        j = 0
        for p in pending:
            self.stats.evaluations += 1
            if p.window is not None and sev is not None and lo is not None and hi is not None:
                s_j, lo_j, hi_j = self.smoother.update(p.t_s, sev[j], lo[j], hi[j])
                if self.baseline is not None and x is not None:
                    cal = self.baseline.observe(p.t_s, x[j], s_j)
                    if cal is not None:  # the windows after this one: judged by it
                        self.model_calibration = cal
                        if self.store is not None:
                            self.store.add(cal, p.t_s)
                        if j + 1 < len(wins):
                            sev[j + 1 :], lo[j + 1 :], hi[j + 1 :] = self._predict(x[j + 1 :])
                            if several is not None and reads_flight_baseline(self.after_model):
                                rest = self._predict_several(x[j + 1 :])
                                for whole, part in zip(several, rest, strict=True):
                                    whole[j + 1 :] = part
                if self.several is not None and several is not None:
                    was = self.several.open
                    s_j, lo_j, hi_j = self.several.choose(
                        p.t_s, (s_j, lo_j, hi_j), (several[0][j], several[1][j], several[2][j])
                    )
                    if self.several.open != was:
                        self._log_gate(p.t_s, self.several.open)
                s = tuple(float(v) for v in s_j)
                iv = tuple((float(a), float(b)) for a, b in zip(lo_j, hi_j, strict=True))
                j += 1
                d = self.rule.update(p.t_s, np.asarray(s), True)
                self.stats.valid += 1
                self.stats.inference_s.append(per_eval_s)
                self._held_severity = s
                ev = Evaluation(
                    p.t_s,
                    s,
                    iv,
                    d.rotor_states,
                    d.monitor_state,
                    d.transitions,
                    d.monitor_changed,
                    p.reason,
                    most_damaged_rotor(s, d.rotor_states),
                    per_eval_s,
                )
            else:
                ev = self._unknown(p)
            self.on_eval(ev)

    def _unknown(self, p: _Pending) -> Evaluation:
        """The evaluation of a state with no valid window: UNKNOWN, with its reason."""
        self._reset_smoothing()
        if p.reason.startswith("no state"):
            self._end_flight()
        d = self.rule.update(p.t_s, None, False)
        self.stats.unknown += 1
        held = self._held_severity
        md = most_damaged_rotor(held, d.rotor_states) if held is not None else 0
        return Evaluation(
            p.t_s, None, None, d.rotor_states, d.monitor_state, (), d.monitor_changed, p.reason, md
        )


def _undriven_reason(motors: tuple[int, ...], since: str) -> str:
    return (
        f"out of domain: motor {', '.join(map(str, motors))} on no output channel "
        f"(SERVOn_FUNCTION){since}: the autopilot does not drive it"
    )


def _trained_after_baseline(after: Model) -> None:
    if not after.meta.after_in_flight_baseline:
        raise ModelError(
            f"model {after.meta.name} ({after.path.name}) was not trained on windows "
            "calibrated by the in-flight baseline"
        )


def _for_several_rotors(several: Model) -> None:
    if several.meta.several_level is None:
        raise ModelError(
            f"model {several.meta.name} ({several.path.name}) is not a model for several "
            "damaged rotors (its card has no several_rotors.level)"
        )


def _check_beside(
    other: Model, model: Model, model_frame: Frame, channel: RotorChannel, pipe: StreamingPipeline
) -> None:
    """``other``, a model that judges beside ``model`` or after it, fits the stream and reads
    ``model``'s windows and rotors (``ModelError`` where it does not)."""
    other.check_compatible(model_frame.name, channel, pipe.cfg.rate_hz, pipe.feature_names)
    if other.meta.window != model.meta.window or other.meta.rotor_count != model.meta.rotor_count:
        raise ModelError(f"model {other.meta.name}: window or rotors differ from {model.meta.name}")
