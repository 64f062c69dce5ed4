"""Helpers shared by the tests of the readers and the pipeline (not a test module).

* Synthetic flights: ``synthetic_samples`` gives samples in arrival order at ArduPilot-like rates;
  ``to_logdata`` groups the same list by stream into the batch path's ``LogData``, so one list
  feeds both paths. ``flight_profile`` is the flight they follow.
* The real logs: ``LOGS`` maps each file in ../shared/data/real_logs to what SOURCES.md says it
  holds (frame, duration, EKF message).

Imported by its module name like ``daemon_helpers`` (pytest puts this folder on ``sys.path``):
``from _helpers import ...``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from monitor.logs.logdata import LogData, Sample, Stream
from monitor.pipeline.resample import wrap_pi

HEXA_PARAMS = {"FRAME_CLASS": 2.0, "FRAME_TYPE": 1.0, "LOG_DISARMED": 0.0} | {
    f"SERVO{i}_FUNCTION": 32.0 + i for i in range(1, 7)
}
QUAD_PARAMS = {"FRAME_CLASS": 1.0, "FRAME_TYPE": 1.0} | {
    f"SERVO{i}_FUNCTION": 32.0 + i for i in range(1, 5)
}


def flight_profile(t: float, duration_s: float) -> dict[str, float]:
    """A smooth flight: armed at 2 s, take-off at 5 s, yaw spinning through +-pi, land at the end."""
    climb = min(max((t - 5.0) / 5.0, 0.0), 1.0) * min(max((duration_s - 4.0 - t) / 3.0, 0.0), 1.0)
    flying = 5.0 <= t <= duration_s - 4.0
    yaw = wrap_pi(np.array([0.6 * t + 3.0]))[0]
    return {
        "pn": 2.0 * math.sin(0.2 * t),
        "pe": 1.5 * math.cos(0.15 * t),
        "pd": -10.0 * climb,
        "vn": 0.4 * math.cos(0.2 * t),
        "ve": -0.225 * math.sin(0.15 * t),
        "vd": 0.3 * math.sin(0.5 * t),
        "roll": 0.1 * math.sin(0.7 * t),
        "pitch": 0.08 * math.cos(0.5 * t),
        "yaw": float(yaw),
        "p": 0.07 * math.cos(0.7 * t),
        "q": -0.04 * math.sin(0.5 * t),
        "r": 0.6,
        "spin": 1.0 if flying else (0.3 if 2.0 <= t <= duration_s - 2.0 else 0.0),
    }


def synthetic_samples(
    duration_s: float = 40.0,
    rotors: int = 6,
    rpm: bool = True,
    rpm_zero: bool = False,
    ekf_gap: tuple[float, float] | None = None,
    nan_at: Iterable[float] = (),
    backwards_at: Iterable[float] = (),
    armed_events: bool = True,
    esc_missing: int | None = None,
) -> list[Sample]:
    """Samples in arrival (time) order, at ArduPilot-like rates with different phases."""
    out: list[tuple[float, int, Sample]] = []

    def emit(
        stream: str, rate_hz: float, phase_s: float, make: Callable[[float], dict[str, float]]
    ):
        n = int((duration_s - phase_s) * rate_hz)
        for i in range(n):
            t = round(phase_s + i / rate_hz, 6)
            out.append((t, len(out), Sample(stream, t, make(t))))

    def att(t: float) -> dict[str, float]:
        f = flight_profile(t, duration_s)
        return {"roll": f["roll"], "pitch": f["pitch"], "yaw": f["yaw"]}

    def rates(t: float) -> dict[str, float]:
        f = flight_profile(t, duration_s)
        return {"p": f["p"], "q": f["q"], "r": f["r"]}

    def ekf(t: float) -> dict[str, float]:
        f = flight_profile(t, duration_s)
        return {k: f[k] for k in ("pn", "pe", "pd", "vn", "ve", "vd")}

    def motors(t: float) -> dict[str, float]:
        spin = flight_profile(t, duration_s)["spin"]
        return {
            f"c{i}": (1000.0 + spin * (550.0 + 20.0 * math.sin(0.3 * t + i))) if spin else 1000.0
            for i in range(1, 15)
        }

    emit("attitude", 10.0, 0.031, att)
    emit("rates", 10.0, 0.031, rates)
    emit("ekf", 10.0, 0.072, ekf)
    emit("motors", 10.0, 0.055, motors)
    if rpm:
        for k in range(1, rotors + 1):
            if k == esc_missing:
                continue

            def esc(t: float, k: int = k) -> dict[str, float]:
                spin = flight_profile(t, duration_s)["spin"]
                value = spin * (5200.0 + 150.0 * math.sin(0.3 * t + k))
                return {"rpm": 0.0 if rpm_zero else value}

            emit(f"esc{k}", 10.0, 0.012 + 0.004 * k, esc)
    if armed_events:
        out.append((2.0, len(out), Sample("armed", 2.0, {"armed": 1.0})))
        end = duration_s - 1.5
        out.append((end, len(out), Sample("armed", end, {"armed": 0.0})))
    out.sort(key=lambda x: (x[0], x[1]))
    samples = [s for _, _, s in out]
    if ekf_gap is not None:
        a, b = ekf_gap
        samples = [s for s in samples if not (s.stream == "ekf" and a <= s.t_s < b)]
    for t_nan in nan_at:
        i = next(i for i, s in enumerate(samples) if s.stream == "attitude" and s.t_s >= t_nan)
        samples[i] = Sample("attitude", samples[i].t_s, samples[i].values | {"roll": math.nan})
    for t_back in backwards_at:
        # a duplicate of a rates sample, then a stale one (time going backwards)
        i = next(i for i, s in enumerate(samples) if s.stream == "rates" and s.t_s >= t_back)
        cur = samples[i]
        samples.insert(i + 1, Sample("rates", cur.t_s - 0.05, cur.values))
        samples.insert(i + 1, Sample("rates", cur.t_s, cur.values))
    return samples


def to_logdata(samples: list[Sample], params: dict[str, float] | None = None) -> LogData:
    """Group samples by stream (arrival order kept) into the batch path's LogData."""
    by: dict[str, list[Sample]] = {}
    for s in samples:
        by.setdefault(s.stream, []).append(s)
    streams = {}
    for name, ss in by.items():
        keys = sorted({k for s in ss for k in s.values})
        streams[name] = Stream(
            name,
            np.array([s.t_s for s in ss]),
            {k: np.array([s.values.get(k, math.nan) for s in ss]) for k in keys},
        )
    return LogData(streams=streams, params=dict(HEXA_PARAMS if params is None else params))


def hexa_log(**kw: object) -> LogData:
    return to_logdata(synthetic_samples(**kw))  # type: ignore[arg-type]


# -- the real logs ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Expected:
    frame: str
    frame_class: int
    frame_type: int
    duration_s: float  # ATT span in SOURCES.md
    ekf_raw: str  # XKF1 or NKF1


HEXA_CW_X = ("hexa-cw-x", 2, 14)
HEXA_PLUS = ("hexa-plus", 2, 0)
QUAD_X = ("quad-x", 1, 1)
LOGS = {
    "hexaplus_rrc_sitl_m3_fail_crash.bin": Expected(*HEXA_PLUS, 35, "XKF1"),
    "hexax_rrc_sitl_m1_fail_crash.bin": Expected(*HEXA_CW_X, 35, "XKF1"),
    "hexax_rrc_sitl_m1m4_fail.bin": Expected(*HEXA_CW_X, 36, "XKF1"),
    "quad_andy8901_real_crash_m1_thrustloss.bin": Expected(*QUAD_X, 35, "XKF1"),
    "quad_discuss_real_ac344_nkf1_0036.bin": Expected(*QUAD_X, 151, "NKF1"),
    "quad_discuss_real_ac346_nkf1_0039.bin": Expected(*QUAD_X, 95, "NKF1"),
    "quad_rrc_real_goodprop_hover_1.bin": Expected(*QUAD_X, 96, "XKF1"),
    "quad_rrc_real_goodprop_straight_1.bin": Expected(*QUAD_X, 103, "XKF1"),
    "quad_rrc_real_propcut05mm_hover_1.bin": Expected(*QUAD_X, 102, "XKF1"),
    "quad_rrc_real_propcut10mm_hover_1.bin": Expected(*QUAD_X, 108, "XKF1"),
    "quad_rrc_real_propcut20mm_straight_1.bin": Expected(*QUAD_X, 110, "XKF1"),
    "quad_rrc_real_propcut25mm_hover_1.bin": Expected(*QUAD_X, 93, "XKF1"),
}
