"""Replay of a recorded ``.bin`` / ``.tlog`` through the same engine as the live daemon.

``--speed max`` runs as fast as the model allows (model calls batched), ``--speed X`` paces the log
at X times real time on the event loop. Output: one JSON line per evaluated state (``--output``),
then a human summary (``Summary.text()``) with the peak severity per rotor and the alerts.
"""

from __future__ import annotations

import asyncio
import json
import logging
import math
import re
import time
from collections import Counter
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import IO

import numpy as np

from monitor.daemon.engine import Engine, Evaluation
from monitor.decision import Transition
from monitor.errors import FdiError, LogFormatError
from monitor.logs.dataflash import HEAD
from monitor.logs.logdata import LogData, Sample
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import detect_frame, frame_configured
from monitor.pipeline.params import ParamTimeline
from monitor.pipeline.timeline import (
    Segment,
    armed_at_start,
    build_timeline,
    choose_rotor_channel,
    heartbeat_type,
    motor_epochs,
)
from monitor.pipeline.window import StreamingPipeline, relative_windows

log = logging.getLogger(__name__)

REPLAY_SUFFIXES = (".bin", ".tlog", ".log")
YIELD_EVERY = 2000  # samples between yields to the event loop at --speed max
REPLAY_BATCH = 256
EXIT_NOTHING_JUDGED = 3  # a replay that could judge no state: exit code, with the reason


def is_replay_source(url: str) -> bool:
    p = Path(url)
    return p.suffix.lower() in REPLAY_SUFFIXES or (p.is_file() and ":" not in url)


@dataclass
class Summary:
    """What a replay found, for the human summary and for tests."""

    source: str
    rotor_count: int
    model: str = ""
    duration_s: float = 0.0
    evaluations: int = 0
    valid: int = 0
    peak: list[tuple[float, float]] = field(default_factory=list)  # per rotor (severity, t_s)
    transitions: list[Transition] = field(default_factory=list)
    reasons: Counter[str] = field(default_factory=Counter)
    domain_error: str = ""
    wall_s: float = 0.0
    replay: bool = True
    # (t_s, model): where a flight was handed to the models for noisy vehicles (Engine.noisy_from)
    noisy_from: list[tuple[float, str]] = field(default_factory=list)

    last: Evaluation | None = None  # the newest valid evaluation
    final: Evaluation | None = None  # the newest evaluation, valid or not
    stopped: Evaluation | None = None  # the first UNKNOWN after the newest valid evaluation

    def add(self, ev: Evaluation) -> None:
        self.evaluations += 1
        self.duration_s = max(self.duration_s, ev.t_s)
        self.transitions.extend(ev.transitions)
        self.final = ev
        if ev.severity is None:
            self.reasons[re.sub(r" \d+/\d+$", "", ev.reason)] += 1  # "window filling 12/100"
            if self.stopped is None:
                self.stopped = ev
            return
        self.valid += 1
        self.last = ev
        self.stopped = None
        if len(self.peak) != len(ev.severity):
            self.peak = [(-1.0, 0.0)] * len(ev.severity)
        for r, s in enumerate(ev.severity):
            if s > self.peak[r][0]:
                self.peak[r] = (s, ev.t_s)

    def judgement(self) -> str:
        """When the last state was judged and, where judgement stopped before the end, why."""
        if self.last is None:
            why = self.domain_error or (self.reasons.most_common(1)[0][0] if self.reasons else "")
            return "no state judged" + (f": {why}" if why else "")
        text = f"last judged state at t = {self.last.t_s:.1f} s"
        if self.stopped is not None:
            text += (
                f"; not judged after it to the end (t = {self.duration_s:.1f} s; first UNKNOWN "
                f"state at t = {self.stopped.t_s:.1f} s): {self.stopped.reason}"
            )
        return text

    def verdict(self) -> str:
        """The rotors not HEALTHY at the last valid state, with their damage, or why none; and
        when judgement stopped before the end, since when and why."""
        text = self._verdict()
        if self.last is not None and self.stopped is not None:
            text += f" (the last judged state); UNKNOWN after it: {self.stopped.reason}"
        return text

    def _verdict(self) -> str:
        ev = self.last
        if ev is None or ev.severity is None:
            return "no valid state: the monitor could not judge this flight"
        bad = [(r + 1, st) for r, st in enumerate(ev.rotor_states) if st.value > 0]
        if not bad:
            return f"all {len(ev.rotor_states)} rotors healthy at t = {ev.t_s:.1f} s"
        parts = []
        for rotor, st in sorted(bad, key=lambda b: -ev.severity[b[0] - 1]):  # type: ignore[index]
            lo, hi = ev.interval[rotor - 1] if ev.interval else (math.nan, math.nan)
            parts.append(
                f"rotor {rotor} damaged, {100 * ev.severity[rotor - 1]:.1f} % of blade span "
                f"(90 % interval {100 * lo:.1f}-{100 * hi:.1f} %, {st.level})"
            )
        return "; ".join(parts) + f" at t = {ev.t_s:.1f} s"

    @property
    def alerts(self) -> list[Transition]:
        return [t for t in self.transitions if t.is_alert]

    def text(self) -> str:
        what = "replay" if self.replay else "live monitoring"
        clock = "log" if self.replay else "vehicle"
        lines = [f"{what} of {self.source}: {self.duration_s:.1f} s of {clock} time"]
        if self.wall_s > 0 and self.replay:
            lines[0] += f" in {self.wall_s:.2f} s ({self.duration_s / self.wall_s:.0f}x real time)"
        lines.append(f"model: {self.model or 'none'}")
        share = 100.0 * (self.evaluations - self.valid) / max(self.evaluations, 1)
        lines.append(
            f"evaluated states: {self.valid} valid, {self.evaluations - self.valid} UNKNOWN "
            f"({share:.0f} %)"
        )
        for t, model in self.noisy_from:
            lines.append(
                f"noisy vehicle: from t = {t:.1f} s judged by {model} (a model for noisy "
                "vehicles) for the rest of that flight"
            )
        if self.domain_error:
            lines.append(f"monitor UNKNOWN throughout: {self.domain_error}")
        elif self.reasons:
            top = ", ".join(f"{why} ({n})" for why, n in self.reasons.most_common(3))
            lines.append(f"UNKNOWN because: {top}")
        if self.peak:
            lines.append("peak severity per rotor:")
            for r, (s, t) in enumerate(self.peak):
                lines.append(f"  rotor {r + 1}: {100.0 * s:5.1f} % at t = {t:.1f} s")
        lines.append("judgement: " + self.judgement())
        lines.append("verdict: " + self.verdict())
        alerts = self.alerts
        if alerts:
            lines.append(f"alerts ({len(alerts)}):")
            for a in alerts:
                lines.append(
                    f"  t = {a.t_s:7.1f} s  rotor {a.rotor}  {a.new.level:8s} "
                    f"damage {100.0 * a.severity:.1f} %"
                )
        else:
            lines.append("alerts: none")
        return "\n".join(lines)


def _bin_source(path: Path, engine: Engine) -> Iterator[Sample]:
    from monitor.logs.dataflash import DataFlashLog
    from monitor.logs.decode import decode_log, iter_samples

    df = DataFlashLog(path)
    logdata = decode_log(df)
    _configure(engine, logdata)
    return iter_samples(df, nonfinite=True)


def _other_source(path: Path, engine: Engine) -> Iterator[Sample]:
    from monitor.logs.readers import iter_log_samples, load_log

    _configure(engine, load_log(path))
    return iter(iter_log_samples(path))


def _configure(engine: Engine, logdata: LogData) -> None:
    params = ParamTimeline.from_log(logdata)
    start = params.initial
    try:
        frame = detect_frame(start, logdata.messages, heartbeat_type(logdata))
        channel, sources, notes = choose_rotor_channel(logdata, frame, PipelineConfig(), params)
        if channel == "rpm" and not engine.has_model(frame, "rpm"):
            if engine.has_model(frame, "pwm"):  # a model for the motor outputs serves it
                channel, sources, notes = choose_rotor_channel(
                    logdata, frame, PipelineConfig(rotor_channel="pwm"), params
                )
                notes = [*notes, f"no ESC rpm model for frame {frame.name}: motor outputs read"]
        epochs, epoch_notes = motor_epochs(frame, channel, params)
        armed0, _ = armed_at_start(logdata, params)
    except FdiError as exc:  # FrameError, MissingDataError: this log is outside the domain
        engine.set_out_of_domain(str(exc))
        return
    if not frame_configured(start, logdata.messages):
        notes.insert(0, f"no frame parameters: frame {frame.name} from the HEARTBEAT type")
    for note in notes + epoch_notes:
        log.info("%s", note)
    if not engine.set_motor_epochs(epochs):
        return

    def make_pipe(pcfg: PipelineConfig) -> StreamingPipeline:
        pcfg = replace(pcfg, rotor_channel=channel)  # the batch path's timeline reads it too
        return StreamingPipeline(
            frame, channel, pcfg, sources=sources, armed_at_start=armed0, motor_epochs=epochs
        )

    if "MOT_PWM_MIN" in start:  # the in-flight baseline's zero of motor effort
        engine.params["MOT_PWM_MIN"] = float(start["MOT_PWM_MIN"])
    engine.configure(frame, channel, make_pipe)


def open_replay(path: str | Path, engine: Engine) -> Iterator[Sample]:
    """Configure ``engine`` from the log's parameters and return its samples in log order."""
    p = Path(path)
    if not p.is_file():
        raise LogFormatError(f"{p}: no such log file")
    if p.suffix.lower() == ".tlog":
        return _other_source(p, engine)
    with p.open("rb") as f:
        head = f.read(3)
    if head[:2] == HEAD:
        return _bin_source(p, engine)
    return _other_source(p, engine)


def _check_samples(p: Path) -> Iterator[Sample]:
    """The samples the streaming path replays, NaN ones included (``open_replay``)."""
    from monitor.logs.decode import iter_samples
    from monitor.logs.readers import iter_log_samples

    if p.suffix.lower() != ".tlog":
        with p.open("rb") as f:
            head = f.read(2)
        if head == b"\xa3\x95":
            from monitor.logs.dataflash import DataFlashLog

            return iter_samples(DataFlashLog(p), nonfinite=True)
    return iter(iter_log_samples(p))


def _log_span(logdata: LogData) -> tuple[float, float]:
    starts = [float(st.t_s[0]) for st in logdata.streams.values() if len(st)]
    ends = [float(st.t_s[-1]) for st in logdata.streams.values() if len(st)]
    return (min(starts), max(ends)) if starts else (0.0, 0.0)


def _read_log(p: Path) -> LogData:
    if p.suffix.lower() != ".tlog":
        with p.open("rb") as f:
            head = f.read(2)
        if head == HEAD:
            from monitor.logs.readers import read_bin

            return read_bin(p)
    from monitor.logs.readers import load_log

    return load_log(p)


async def _run_batch(p: Path, engine: Engine, stop: asyncio.Event) -> None:
    """``--speed max``: the batch path (``build_timeline`` and windows, the same windows as the
    streaming path, proven by ``tests/monitor/test_streaming_identity.py``), batched inference,
    and the alert rule over the states in time order. Where there is no state, an invalid update
    every ``max(grid period, stale_s)``; while a segment's window fills, one per state."""
    logdata = await asyncio.to_thread(_read_log, p)  # the loop stays free for signals
    _configure(engine, logdata)
    if engine.model is not None and not engine.domain_error:  # the input checks, on the
        await asyncio.to_thread(engine.check_log, _check_samples(p))  # streaming path's samples
    t_first, t_last = _log_span(logdata)
    pcfg = engine.pipe.cfg if engine.pipe is not None else PipelineConfig()
    tick = max(1.0 / pcfg.rate_hz, engine.stale_s)
    segments: list[Segment] = []
    if engine.model is not None and not engine.domain_error:
        try:
            segments = build_timeline(logdata, pcfg).segments
        except FdiError as exc:
            engine.set_out_of_domain(str(exc))
    no_state = engine.domain_error or "no state (disarmed, rotors stopped or a gap)"
    cursor = t_first
    t_len, stride = pcfg.window, engine.stride
    for seg in segments:
        for t in np.arange(cursor, float(seg.t_s[0]), tick):
            engine.push_unknown(float(t), no_state)
        n = len(seg)
        for i in range(min(t_len - 1, n)):
            engine.push_unknown(float(seg.t_s[i]), f"window filling {i + 1}/{t_len}")
        if n >= t_len:
            view = np.lib.stride_tricks.sliding_window_view(seg.states, t_len, axis=0)  # (W,F,T)
            for start in range(0, view.shape[0], REPLAY_BATCH):
                chunk = relative_windows(view[start : start + REPLAY_BATCH].transpose(0, 2, 1))
                for j in range(chunk.shape[0]):
                    if (start + j) % stride == 0:
                        engine.push_window(float(seg.t_s[t_len - 1 + start + j]), chunk[j])
                await asyncio.sleep(0)
                if stop.is_set():
                    return
        cursor = float(seg.t_s[-1]) + tick
    for t in np.arange(cursor, t_last + 1e-9, tick):
        engine.push_unknown(float(t), no_state)


async def run_replay(
    path: str | Path,
    engine: Engine,
    summary: Summary,
    speed: float | None,
    stop: asyncio.Event,
) -> Summary:
    """Replay ``path`` through ``engine``; its ``on_eval`` should come from :func:`emitter`."""
    t_wall0 = time.perf_counter()
    p = Path(path)
    if speed is None:
        await _run_batch(p, engine, stop)
        engine.flush()
        summary.model = model_name(engine)
        summary.noisy_from = noisy_from(engine)
        summary.domain_error = engine.domain_error
        summary.wall_s = time.perf_counter() - t_wall0
        return summary
    samples = open_replay(path, engine)
    summary.model = model_name(engine)
    t_log0: float | None = None
    n = 0
    for s in samples:
        if stop.is_set():
            log.info("replay stopped at t = %.1f s", s.t_s)
            break
        if speed is not None:
            if t_log0 is None:
                t_log0 = s.t_s
            ahead = (s.t_s - t_log0) / speed - (time.perf_counter() - t_wall0)
            if ahead > 0.002:
                await asyncio.sleep(ahead)
        engine.push(s)
        n += 1
        if n % YIELD_EVERY == 0:
            await asyncio.sleep(0)
    engine.flush()
    summary.noisy_from = noisy_from(engine)
    summary.domain_error = engine.domain_error
    summary.wall_s = time.perf_counter() - t_wall0
    return summary


def model_name(engine: Engine) -> str:
    """The vehicle's own model, as the summary names it."""
    m = engine.own_model
    return f"{m.meta.name} {m.meta.version} ({m.path.name})" if m is not None else ""


def noisy_from(engine: Engine) -> list[tuple[float, str]]:
    """Where the engine handed a flight to the models for noisy vehicles, as the summary says it."""
    return [
        (t, f"{m.meta.name} {m.meta.version} ({m.path.parent.name}/{m.path.name})")
        for t, m in engine.noisy_from
    ]


def emitter(
    summary: Summary, jsonl: IO[str] | None, extra: Callable[[Evaluation], None] | None = None
) -> Callable[[Evaluation], None]:
    def emit(ev: Evaluation) -> None:
        summary.add(ev)
        if jsonl is not None:
            jsonl.write(json.dumps(ev.to_json(), separators=(",", ":")) + "\n")
        if extra is not None:
            extra(ev)

    return emit
