"""One replayed flight, kept whole for the report: every evaluated state, the raw streams, truth.

:func:`replay_log` runs the daemon's replay (``Daemon._run_replay``: ``run_replay`` on the
``Daemon``'s own engine, the path of ``fdi-monitor --connect LOG``) with the replay emitter's
``extra`` hook recording each ``Evaluation``; nothing here judges a rotor. The raw streams the
page plots (rotor channel, attitude, rates, EKF position) are read from the log by the same
reader the replay uses. numpy only: the plotting libraries live in ``monitor.report.page``.
"""

from __future__ import annotations

import asyncio
import io
import json
import logging
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.decision import DecisionConfig, Transition
from monitor.errors import FdiError
from monitor.logs.logdata import LogData
from monitor.pipeline.frames import Frame
from monitor.pipeline.timeline import rotor_sources

log = logging.getLogger(__name__)

FloatArray = npt.NDArray[np.float64]
MAX_POINTS = 4000  # per plotted trace: longer series are thinned evenly
KIND = "blade tip loss"  # what the model's severity measures (fraction of blade span)
BASELINE_NAMES = {-1: "off", 0: "learning", 1: "learnt", 2: "abandoned"}


@dataclass(frozen=True)
class RotorVerdict:
    rotor: int  # ArduPilot motor number
    state: str  # HEALTHY / SUSPECT / FAULT / UNKNOWN
    severity: float  # fraction of blade span, NaN without a valid state
    lo: float
    hi: float


@dataclass(frozen=True)
class TruthFault:
    rotor: int
    kind: str
    severity: float
    onset_s: float


@dataclass
class FlightRecord:
    """What the report shows of one log; arrays over evaluated states ``(E,)`` / ``(E, R)``."""

    log: str
    rotor_count: int
    frame: Frame | None
    channel: str
    t_s: FloatArray
    severity: FloatArray  # NaN where the state is UNKNOWN
    lo: FloatArray
    hi: FloatArray
    monitor_state: list[str]
    rotor_states: list[list[str]]  # as published (UNKNOWN while the monitor is)
    reasons: list[str]
    baseline_state: list[int]
    transitions: list[Transition]
    summary_text: str
    verdict_text: str
    unknown_share: float
    unknown_reasons: list[tuple[str, int]]
    domain_error: str
    decision: DecisionConfig
    model: dict[str, str] = field(default_factory=dict)
    calibration: dict[str, str] = field(default_factory=dict)
    baseline: dict[str, str] = field(default_factory=dict)
    streams: dict[str, dict[str, FloatArray]] = field(default_factory=dict)
    truth: list[TruthFault] | None = None  # None: not a simulated log (no label beside it)
    vehicle: str = ""
    wall_s: float = 0.0

    @property
    def alerts(self) -> list[Transition]:
        return [t for t in self.transitions if t.is_alert]

    @property
    def first_alert(self) -> Transition | None:
        alerts = self.alerts
        return alerts[0] if alerts else None

    def final(self) -> list[RotorVerdict]:
        """Each rotor at the last valid state (UNKNOWN and NaN where there is none)."""
        valid = np.flatnonzero(np.isfinite(self.severity[:, 0])) if len(self.t_s) else np.zeros(0)
        if len(valid) == 0:
            nan = math.nan
            return [RotorVerdict(r + 1, "UNKNOWN", nan, nan, nan) for r in range(self.rotor_count)]
        i = int(valid[-1])
        return [
            RotorVerdict(
                r + 1,
                self.rotor_states[i][r],
                float(self.severity[i, r]),
                float(self.lo[i, r]),
                float(self.hi[i, r]),
            )
            for r in range(self.rotor_count)
        ]

    def damaged(self) -> list[RotorVerdict]:
        """The rotors not HEALTHY at the last valid state, worst first."""
        bad = [v for v in self.final() if v.state in ("SUSPECT", "FAULT")]
        return sorted(bad, key=lambda v: -v.severity)


def _thin(n: int, max_points: int = MAX_POINTS) -> npt.NDArray[np.intp]:
    step = max(1, math.ceil(n / max_points))
    return np.arange(0, n, step, dtype=np.intp)


def _streams(logdata: LogData, frame: Frame | None, channel: str) -> dict[str, dict[str, Any]]:
    out: dict[str, dict[str, FloatArray]] = {}
    for name, fields in (
        ("attitude", ("roll", "pitch", "yaw")),
        ("rates", ("p", "q", "r")),
        ("ekf", ("pn", "pe", "pd")),
    ):
        st = logdata.streams.get(name)
        if st is None or len(st) == 0:
            continue
        keep = _thin(len(st))
        out[name] = {"t_s": np.asarray(st.t_s, dtype=np.float64)[keep]}
        for f in fields:
            if f in st.values:
                out[name][f] = np.asarray(st.values[f], dtype=np.float64)[keep]
    if frame is not None and channel in ("rpm", "pwm"):
        try:
            sources, _ = rotor_sources(frame, channel, logdata.params)  # type: ignore[arg-type]
        except FdiError as exc:
            log.warning("rotor channel not plotted: %s", exc)
            return out
        for k, (stream, fname) in enumerate(sources):
            st = logdata.streams.get(stream)
            if st is None or fname not in st.values or len(st) == 0:
                continue
            keep = _thin(len(st))
            out[f"rotor{k + 1}"] = {
                "t_s": np.asarray(st.t_s, dtype=np.float64)[keep],
                "value": np.asarray(st.values[fname], dtype=np.float64)[keep],
            }
    return out


def read_truth(log_path: Path) -> list[TruthFault] | None:
    """The faults of the simulator's label beside the log (``flight.json``); None without one.
    A label that cannot be read is logged and the page shows no truth (never a crash)."""
    p = log_path.with_suffix(".json")
    if not p.is_file():
        return None
    try:
        data = json.loads(p.read_text())
        return [
            TruthFault(int(f["rotor"]), str(f["kind"]), float(f["severity"]), float(f["onset_s"]))
            for f in data["faults"]
        ]
    except (OSError, UnicodeDecodeError, ValueError, KeyError, TypeError) as exc:
        log.warning("%s: label not read, no truth shown: %s", p, exc)
        return None


def _vehicle(log_path: Path, logdata: LogData | None) -> str:
    label = log_path.with_suffix(".json")
    if label.is_file():
        try:
            airframe = json.loads(label.read_text()).get("airframe", {})
            if isinstance(airframe, dict) and "id" in airframe:
                return f"sim:{airframe['id']}"
        except (OSError, UnicodeDecodeError, ValueError):
            pass
    if logdata is not None and "SYSID_THISMAV" in logdata.params:
        return f"sysid {int(logdata.params['SYSID_THISMAV'])}"
    return ""


def monitor_config(
    log_path: str | Path,
    *,
    config: str | None = None,
    model: str | None = None,
    calibration: str | None = None,
    in_flight_baseline: bool | None = None,
) -> Any:
    """The daemon's configuration for replaying ``log_path`` at full speed, loaded as
    ``fdi-monitor --connect LOG`` loads it (file, environment, then these flags)."""
    from monitor.daemon.config import cli_overrides, config_path, load_config

    cli = cli_overrides(
        {
            "link.url": str(log_path),
            "model.path": model,
            "model.calibration": calibration,
            "in_flight_baseline.enabled": None
            if in_flight_baseline is None
            else str(in_flight_baseline),
            "in_flight_baseline.motor_outputs": "false" if in_flight_baseline is False else None,
            "output.jsonl": "",
            "replay.speed": "max",
        }
    )
    return load_config(config_path(config, os.environ), os.environ, cli)


class _Recorder:
    def __init__(self, baseline_state: Any) -> None:
        self._baseline_state = baseline_state
        self.evals: list[Any] = []
        self.baseline: list[int] = []

    def add(self, ev: Any) -> None:
        self.evals.append(ev)
        self.baseline.append(int(self._baseline_state()))


def replay_log(log_path: str | Path, cfg: Any | None = None) -> FlightRecord:
    """Replay ``log_path`` as ``fdi-monitor --connect LOG`` does and keep everything it saw."""
    from prometheus_client import CollectorRegistry

    from monitor.daemon.live import Daemon
    from monitor.daemon.replay import _read_log, emitter
    from monitor.daemon.sdnotify import Notifier

    p = Path(log_path)
    cfg = cfg if cfg is not None else monitor_config(p)
    out = io.StringIO()
    daemon = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=out)
    engine = daemon.engine
    rec = _Recorder(lambda: engine.baseline_state)
    # what Daemon.run() installs before a replay, plus the recorder (the emitter's extra hook)
    daemon._emit = emitter(daemon.summary, None, rec.add)
    asyncio.run(daemon._run_replay())
    summary = daemon.summary
    try:
        logdata: LogData | None = _read_log(p)
    except (FdiError, OSError) as exc:
        log.warning("%s: raw streams not plotted: %s", p, exc)
        logdata = None
    return _record(p, daemon, rec, summary, out.getvalue(), logdata)


def _record(
    p: Path, daemon: Any, rec: _Recorder, summary: Any, text: str, logdata: LogData | None
) -> FlightRecord:
    engine = daemon.engine
    frame = engine.frame
    if engine.model is not None:
        r = engine.model.meta.rotor_count
    else:  # out of domain: the vehicle's own rotors
        r = frame.rotor_count if frame is not None else engine.rotor_count
    e = len(rec.evals)
    sev = np.full((e, r), np.nan)
    lo = np.full((e, r), np.nan)
    hi = np.full((e, r), np.nan)
    for i, ev in enumerate(rec.evals):
        if ev.severity is not None and len(ev.severity) == r:
            sev[i] = ev.severity
            if ev.interval is not None:
                lo[i] = [a for a, _ in ev.interval]
                hi[i] = [b for _, b in ev.interval]
    states = [list(ev.reported_states)[:r] for ev in rec.evals]
    states = [s + ["UNKNOWN"] * (r - len(s)) for s in states]
    channel = str(engine.channel or "")
    return FlightRecord(
        log=str(p),
        rotor_count=r,
        frame=frame,
        channel=channel,
        t_s=np.array([ev.t_s for ev in rec.evals], dtype=np.float64),
        severity=sev,
        lo=lo,
        hi=hi,
        monitor_state=[ev.monitor_state.name for ev in rec.evals],
        rotor_states=states,
        reasons=[ev.reason for ev in rec.evals],
        baseline_state=rec.baseline,
        transitions=list(summary.transitions),
        summary_text=text.strip(),
        verdict_text=summary.verdict(),
        unknown_share=(summary.evaluations - summary.valid) / max(summary.evaluations, 1),
        unknown_reasons=summary.reasons.most_common(),
        domain_error=summary.domain_error,
        decision=daemon.cfg.decision,
        model=_model_info(engine),
        calibration=_calibration_info(daemon),
        baseline=_baseline_info(engine, rec.baseline),
        streams=_streams(logdata, frame, channel) if logdata is not None else {},
        truth=read_truth(p),
        vehicle=_vehicle(p, logdata),
        wall_s=float(summary.wall_s),
    )


def _model_info(engine: Any) -> dict[str, str]:
    m = engine.own_model
    if m is None:
        return {"model": "none", "why": engine.domain_error or "no model fits this log"}
    meta = m.meta
    info = {
        "model": f"{meta.name} {meta.version}",
        "file": m.path.name,
        "frame": meta.frame,
        "rotor channel": meta.rotor_channel,
        "rate": f"{meta.rate_hz:g} Hz, window {meta.window} states",
        "architecture": meta.arch or "?",
        "created": meta.created_utc or "?",
        "interval": f"two-sided, z = {meta.interval_z:.3f}, gain {meta.interval_gain:.3f}",
    }
    if engine.model_order is not None:
        info["motor order"] = "model rotors read vehicle motors " + ",".join(
            map(str, engine.model_order)
        )
    if engine.noisy_from:  # flights out of the model's noise domain (monitor.model.noise)
        info["noisy vehicle"] = "; ".join(
            f"from t = {t:.1f} s judged by {n.meta.name} {n.meta.version} "
            f"({n.path.parent.name}/{n.path.name})"
            for t, n in engine.noisy_from
        )
    return info


def _calibration_info(daemon: Any) -> dict[str, str]:
    cal = daemon.engine.calibration
    if cal is None:
        return {"calibration": "none: the model's own healthy baseline"}
    return {
        "calibration": daemon.cfg.model.calibration,
        "frame": cal.frame,
        "rotor channel": cal.rotor_channel,
        "rotor shares": " ".join(f"{s:.3f}" for s in cal.share),
        "flights": str(cal.n_flights),
    }


def _baseline_info(engine: Any, states: Sequence[int]) -> dict[str, str]:
    bc = engine.baseline.cfg if engine.baseline is not None else engine.baseline_cfg
    final = states[-1] if states else -1
    ever = sorted({BASELINE_NAMES.get(s, str(s)) for s in states})
    return {
        "in-flight baseline": "on" if engine.baseline is not None else "off",
        "state at the end": BASELINE_NAMES.get(final, str(final)),
        "states seen": ", ".join(ever) or "none",
        "steady states to learn": str(bc.steady_states),
    }
