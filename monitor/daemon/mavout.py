"""What the daemon sends over MAVLink: heartbeat, rate requests, NAMED_VALUE_FLOAT, STATUSTEXT.

Pure builders returning pymavlink message objects (``MavCodec.encode`` packs them), and the
STATUSTEXT rate limiter, which runs on vehicle time like everything the daemon decides.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from monitor.daemon.link import MAVLinkMessage, mavlink2
from monitor.decision import MonitorState, RotorState, Transition
from monitor.model.noise import RATE_NOISE_REASON, ROTOR_NOISE_REASON

# What the monitor reads, asked for with SET_MESSAGE_INTERVAL.
REQUESTED_MESSAGES = (
    mavlink2.MAVLINK_MSG_ID_ATTITUDE,
    mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    mavlink2.MAVLINK_MSG_ID_ESC_TELEMETRY_1_TO_4,
    mavlink2.MAVLINK_MSG_ID_ESC_TELEMETRY_5_TO_8,
    mavlink2.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,
    mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
)
SEVERITY_OF_STATE = {
    RotorState.HEALTHY: mavlink2.MAV_SEVERITY_INFO,
    RotorState.SUSPECT: mavlink2.MAV_SEVERITY_WARNING,
    RotorState.FAULT: mavlink2.MAV_SEVERITY_CRITICAL,
}


def heartbeat() -> MAVLinkMessage:
    return mavlink2.MAVLink_heartbeat_message(
        mavlink2.MAV_TYPE_ONBOARD_CONTROLLER,
        mavlink2.MAV_AUTOPILOT_INVALID,
        0,
        0,
        mavlink2.MAV_STATE_ACTIVE,
        3,
    )


def set_message_interval(
    target_system: int, target_component: int, msg_id: int, rate_hz: float
) -> MAVLinkMessage:
    interval_us = 1e6 / rate_hz
    return mavlink2.MAVLink_command_long_message(
        target_system,
        target_component,
        mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL,
        0,
        float(msg_id),
        float(interval_us),
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    )


def rate_requests(
    target_system: int, target_component: int, rate_hz: float
) -> list[MAVLinkMessage]:
    return [
        set_message_interval(target_system, target_component, m, rate_hz)
        for m in REQUESTED_MESSAGES
    ]


# Parameters the monitor reads from the vehicle: the frame and the motor-to-output mapping.
# asked of the vehicle at link-up: its frame, its motor outputs, and MOT_PWM_MIN (the zero of a
# motor output's effort, for the in-flight baseline); the output range and the mixer's limits for
# the motor-failure rules (monitor.model.failure)
FRAME_PARAMS = (
    "FRAME_CLASS",
    "FRAME_TYPE",
    *(f"SERVO{n}_FUNCTION" for n in range(1, 13)),
    "MOT_PWM_MIN",
    "MOT_PWM_MAX",
    "MOT_SPIN_MIN",
    "MOT_SPIN_MAX",
)


def param_requests(target_system: int, target_component: int) -> list[MAVLinkMessage]:
    return [
        mavlink2.MAVLink_param_request_read_message(
            target_system, target_component, name.encode(), -1
        )
        for name in FRAME_PARAMS
    ]


def named_values(
    time_boot_ms: int, severity: Sequence[float] | None, most_damaged: int
) -> list[MAVLinkMessage]:
    """FDI_R1..FDI_Rn (severity in %), FDI_MAX and FDI_ROTOR (0 for none). NaN while UNKNOWN."""
    t = int(time_boot_ms) & 0xFFFFFFFF
    out = []
    vals = [math.nan] * 6 if severity is None else [100.0 * float(s) for s in severity]
    for r, v in enumerate(vals):
        out.append(mavlink2.MAVLink_named_value_float_message(t, f"FDI_R{r + 1}".encode(), v))
    peak = max(vals) if severity is not None and vals else math.nan
    out.append(mavlink2.MAVLink_named_value_float_message(t, b"FDI_MAX", peak))
    out.append(mavlink2.MAVLink_named_value_float_message(t, b"FDI_ROTOR", float(most_damaged)))
    return out


def failure_values(time_boot_ms: int, failed: Sequence[int]) -> list[MAVLinkMessage]:
    """FDI_FAIL: the first motor named failed (0 for none); FDI_FAILN: how many are."""
    t = int(time_boot_ms) & 0xFFFFFFFF
    first = float(failed[0]) if failed else 0.0
    return [
        mavlink2.MAVLink_named_value_float_message(t, b"FDI_FAIL", first),
        mavlink2.MAVLink_named_value_float_message(t, b"FDI_FAILN", float(len(failed))),
    ]


def failure_text(text: str) -> tuple[int, str]:
    """``FDI: motor 3 failed (dead)``, critical: sent at once, outside the rate limit."""
    return mavlink2.MAV_SEVERITY_CRITICAL, text[:50]


def statustext(severity: int, text: str) -> MAVLinkMessage:
    return mavlink2.MAVLink_statustext_message(severity, text[:50].encode(), 0, 0)


def transition_text(tr: Transition) -> tuple[int, str]:
    return SEVERITY_OF_STATE[tr.new], (
        f"FDI: rotor {tr.rotor} damage {100.0 * tr.severity:.0f}% ({tr.new.level})"
    )


# reasons too long for a STATUSTEXT's 50 characters, by their start: what the pilot reads
_SHORT_REASONS = (
    (RATE_NOISE_REASON, "vehicle noisier than model"),
    (ROTOR_NOISE_REASON, "rotors noisier than model"),
)


def monitor_text(state: MonitorState, reason: str) -> tuple[int, str]:
    if state is MonitorState.UNKNOWN:
        short = next((s for start, s in _SHORT_REASONS if reason.startswith(start)), reason)
        return mavlink2.MAV_SEVERITY_INFO, f"FDI: monitor UNKNOWN ({short})"[:50]
    return mavlink2.MAV_SEVERITY_INFO, "FDI: monitor active"


def baseline_text(state: int) -> tuple[int, str] | None:
    """The in-flight baseline's news (``Engine.baseline_state``): learnt, or abandoned."""
    if state == 1:
        return mavlink2.MAV_SEVERITY_INFO, "FDI: in-flight baseline learnt"
    if state == 2:
        return mavlink2.MAV_SEVERITY_NOTICE, "FDI: no in-flight baseline (reads damaged)"
    return None


def noisy_text(noisy: bool) -> tuple[int, str]:
    """The flight's models: those for noisy vehicles (``Engine.noisy``), or the vehicle's own."""
    if noisy:
        return mavlink2.MAV_SEVERITY_NOTICE, "FDI: noisy vehicle, realistic models judge"
    return mavlink2.MAV_SEVERITY_INFO, "FDI: vehicle's own models judge"


@dataclass
class _Pending:
    key: str
    severity: int
    text: str


class StatusLimiter:
    """At most one STATUSTEXT per ``min_interval_s`` of vehicle time.

    Messages queue by key (``rotor3``, ``monitor``): a newer message for the same key replaces an
    unsent older one, so a burst of changes ends with the current state. The most severe message
    (lowest MAV_SEVERITY) goes first.
    """

    def __init__(self, min_interval_s: float) -> None:
        self.min_interval_s = min_interval_s
        self._pending: dict[str, _Pending] = {}
        self._last_sent_s: float | None = None
        self.merged = 0

    def offer(self, key: str, severity: int, text: str) -> None:
        if key in self._pending:
            self.merged += 1
        self._pending[key] = _Pending(key, severity, text)

    def due(self, now_s: float) -> list[tuple[int, str]]:
        """What may go out now (at most one message)."""
        if not self._pending:
            return []
        if (
            self._last_sent_s is not None
            and now_s >= self._last_sent_s
            and now_s - self._last_sent_s < self.min_interval_s
        ):
            return []
        best = min(self._pending.values(), key=lambda p: p.severity)
        del self._pending[best.key]
        self._last_sent_s = now_s
        return [(best.severity, best.text)]

    def flush(self) -> list[tuple[int, str]]:
        """Everything still pending, most severe first (at shutdown or end of replay)."""
        out = sorted(self._pending.values(), key=lambda p: p.severity)
        self._pending.clear()
        return [(p.severity, p.text) for p in out]
