"""The MAVLink side of ``fdi-sitl fly``: a live ArduCopter as a ground station sees it.

``Vehicle`` streams the latest simulated state (a ``VehicleSource``, the simulator behind an
adapter: ``sitl.fly.SimSource``) at ArduCopter's default rates in vehicle time, honours
SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL, REQUEST_MESSAGE and REQUEST_DATA_STREAM, serves
parameters, takes a fault at run time (PARAM_SET SIM_FDI_* or COMMAND_LONG MAV_CMD_USER_1) and
writes what a companion sends (STATUSTEXT, NAMED_VALUE_FLOAT) into the log as MSG and NVF records.
The messages, parameters and the fault protocol are documented in ``sitl.fly``.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from monitor.pipeline.frames import MAV_TYPE_HEXAROTOR, MAV_TYPE_QUADROTOR, Frame, frame_by_name
from sitl.dflayouts import log_params
from sitl.dflog import START_US, LogWriter, concat_traces
from sitl.trace import FlightTrace

log = logging.getLogger(__name__)

HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = -35.363261, 149.165230, 584.0  # ArduPilot SITL's CMAC
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MODE_FLAGS = 1 | 8 | 16  # CUSTOM_MODE_ENABLED | GUIDED_ENABLED | STABILIZE_ENABLED
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_STATE_STANDBY, MAV_STATE_ACTIVE = 3, 4
MAV_CMD_USER_1 = 31010
COPTER_MODE_GUIDED = 4
PARAM_REAL32 = 9
TICK_S = 0.05  # vehicle time advanced per loop iteration (messages go out at up to 20 Hz)

# message -> (default Hz, ArduPilot stream group ids it belongs to)
STREAMS: dict[str, tuple[float, tuple[int, ...]]] = {
    "HEARTBEAT": (1.0, ()),
    "SYS_STATUS": (1.0, (2,)),
    "ATTITUDE": (10.0, (10,)),
    "ATTITUDE_QUATERNION": (0.0, ()),
    "LOCAL_POSITION_NED": (10.0, (6,)),
    "GLOBAL_POSITION_INT": (10.0, (6,)),
    "ESC_TELEMETRY_1_TO_4": (10.0, (12,)),
    "ESC_TELEMETRY_5_TO_8": (10.0, (12,)),
    "SERVO_OUTPUT_RAW": (10.0, (3,)),
}
ALL_STREAMS_GROUP = 0


class VehicleSource(Protocol):
    """What the live vehicle needs from a simulator (``sitl.sim.Simulator`` behind an adapter)."""

    rate_hz: float
    frame: str
    params: dict[str, float]

    def advance(self, samples: int) -> FlightTrace: ...  # the next ``samples`` trace samples

    def inject(self, rotor: int, kind: str, severity: float, blades: str) -> None: ...

    def label_base(self) -> dict[str, Any]: ...  # seed, mission, wind, airframe for the label


@dataclass
class Fault:
    rotor: int
    kind: str
    severity: float
    onset_s: float
    blades: str = "all"
    pwm_us: float = 1000.0  # a forced output's value (sitl.faults)


class Vehicle:
    """The MAVLink side: streams from the latest simulated state, handlers for what comes in."""

    def __init__(
        self,
        conn: Any,
        source: VehicleSource,
        writer: LogWriter | None,
        sysid: int = 1,
        compid: int = 1,
        esc_telemetry: bool = True,
    ) -> None:
        self.conn, self.src, self.writer = conn, source, writer
        # streams this vehicle has no hardware for (no ESC telemetry: the common vehicle)
        self.silent = frozenset(
            () if esc_telemetry else ("ESC_TELEMETRY_1_TO_4", "ESC_TELEMETRY_5_TO_8")
        )
        self.mav = conn.mav
        self.frame: Frame = frame_by_name(source.frame)
        self.sysid, self.compid = sysid, compid
        self.t_s = 0.0
        self.state: FlightTrace | None = None
        self.interval_s: dict[str, float] = {}
        self.next_s: dict[str, float] = {}
        for name, (hz, _) in STREAMS.items():
            self._set_rate(name, hz)
        if self.frame.rotor_count <= 4:
            self._set_rate("ESC_TELEMETRY_5_TO_8", 0.0)
        self.params: dict[str, float] = log_params(self.frame, source.params)
        self.params.update(
            SYSID_THISMAV=float(sysid),
            SIM_FDI_ROTOR=0.0,
            SIM_FDI_SEV=0.0,
            SIM_FDI_KIND=0.0,
            SIM_FDI_BLADES=0.0,
        )
        self.faults: list[Fault] = []
        self.received: dict[str, int] = {}
        self.esc_count = 0
        self._unlogged: list[FlightTrace] = []
        self.handlers: dict[str, Callable[[Any], None]] = {
            "COMMAND_LONG": self._on_command,
            "REQUEST_DATA_STREAM": self._on_request_data_stream,
            "PARAM_REQUEST_LIST": self._on_param_list,
            "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_SET": self._on_param_set,
            "STATUSTEXT": self._on_statustext,
            "NAMED_VALUE_FLOAT": self._on_named_value,
        }
        self.mav.srcSystem, self.mav.srcComponent = sysid, compid

    # -- rates --------------------------------------------------------------------------------
    def _set_rate(self, name: str, hz: float) -> None:
        hz = 0.0 if name in self.silent else hz
        self.interval_s[name] = 1.0 / hz if hz > 0 else 0.0
        self.next_s[name] = self.t_s

    def _msg_name(self, msg_id: int) -> str | None:
        for name in STREAMS:
            if getattr(self.mav, "_id_" + name, None) == msg_id or _msg_id(name) == msg_id:
                return name
        return None

    # -- incoming -----------------------------------------------------------------------------
    def poll(self) -> None:
        while True:
            try:
                msg = self.conn.recv_match(blocking=False)
            except (OSError, ValueError) as exc:  # a bad datagram or a refused send: counted
                self.received["_errors"] = self.received.get("_errors", 0) + 1
                log.debug("receive error: %s", exc)
                continue
            if msg is None:
                return
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.received["_errors"] = self.received.get("_errors", 0) + 1
                continue
            self.received[kind] = self.received.get(kind, 0) + 1
            handler = self.handlers.get(kind)
            if handler is not None and _for_us(msg, self.sysid):
                try:
                    handler(msg)
                except (ValueError, OverflowError) as exc:  # NaN or absurd fields: counted, skipped
                    self.received["_refused"] = self.received.get("_refused", 0) + 1
                    log.warning("ignored %s: %s", kind, exc)

    def _ack(self, msg: Any, result: int) -> None:
        self.mav.command_ack_send(
            msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )

    def _on_command(self, msg: Any) -> None:
        cmd = int(msg.command)
        if cmd == 511:  # SET_MESSAGE_INTERVAL
            name = self._msg_name(int(msg.param1))
            if name is None:
                return self._ack(msg, 3)  # UNSUPPORTED
            us = float(msg.param2)
            hz = STREAMS[name][0] if us == 0 else (0.0 if us < 0 else 1e6 / us)
            self._set_rate(name, hz)
            return self._ack(msg, 0)
        if cmd == 510:  # GET_MESSAGE_INTERVAL
            name = self._msg_name(int(msg.param1))
            interval = (
                -1 if name is None or not self.interval_s[name] else self.interval_s[name] * 1e6
            )
            self.mav.message_interval_send(int(msg.param1), int(interval))
            return self._ack(msg, 0)
        if cmd in (512, 520):  # REQUEST_MESSAGE, REQUEST_AUTOPILOT_CAPABILITIES
            wanted = int(msg.param1) if cmd == 512 else 148
            if wanted == 148:
                self._send_version()
            elif (name := self._msg_name(wanted)) is not None:
                self._send(name)
            else:
                return self._ack(msg, 3)
            return self._ack(msg, 0)
        if cmd == MAV_CMD_USER_1:
            if not all(math.isfinite(x) for x in (msg.param1, msg.param2, msg.param3, msg.param4)):
                return self._ack(msg, 2)  # DENIED
            kind = "loe" if round(msg.param3) == 1 else "tip_loss"
            blades = "one" if round(msg.param4) == 1 else "all"
            ok = self.inject(int(round(msg.param1)), kind, float(msg.param2), blades)
            return self._ack(msg, 0 if ok else 2)  # ACCEPTED or DENIED
        self._ack(msg, 3)

    def _on_request_data_stream(self, msg: Any) -> None:
        group, hz = int(msg.req_stream_id), float(msg.req_message_rate)
        on = bool(msg.start_stop) and hz > 0
        for name, (_, groups) in STREAMS.items():
            if group == ALL_STREAMS_GROUP and groups or group in groups:
                self._set_rate(name, hz if on else 0.0)

    def _param_send(self, name: str) -> None:
        names = list(self.params)
        self.mav.param_value_send(
            name.encode(), self.params[name], PARAM_REAL32, len(names), names.index(name)
        )

    def _on_param_list(self, msg: Any) -> None:
        for name in self.params:
            self._param_send(name)

    def _on_param_read(self, msg: Any) -> None:
        names = list(self.params)
        pid = _text(msg.param_id)
        if msg.param_index >= 0 and msg.param_index < len(names):
            pid = names[msg.param_index]
        if pid in self.params:
            self._param_send(pid)

    def _on_param_set(self, msg: Any) -> None:
        pid = _text(msg.param_id)
        if pid not in self.params:
            return
        value = float(msg.param_value)
        if not math.isfinite(value):
            raise ValueError(f"PARAM_SET {pid}: value {value}")
        if pid == "SIM_FDI_SEV":
            rotor = int(self.params["SIM_FDI_ROTOR"])
            kind = "loe" if round(self.params["SIM_FDI_KIND"]) == 1 else "tip_loss"
            blades = "one" if round(self.params["SIM_FDI_BLADES"]) == 1 else "all"
            if not self.inject(rotor, kind, value, blades):
                self._param_send(pid)  # unchanged value tells the sender it was refused
                return
        elif pid.startswith("SIM_FDI_") or pid == "SYSID_THISMAV":
            pass
        else:
            log.info("PARAM_SET %s=%g (the simulation does not change with it)", pid, value)
        self.params[pid] = value
        self._param_send(pid)

    def _on_statustext(self, msg: Any) -> None:
        if self.writer is not None:
            src = f"SRC={msg.get_srcSystem()}/{msg.get_srcComponent()}:"
            self.writer.message(self.t_s, src + _text(msg.text))

    def _on_named_value(self, msg: Any) -> None:
        if self.writer is not None:
            self.writer.named_value(self.t_s, _text(msg.name), float(msg.value))

    def inject(self, rotor: int, kind: str, severity: float, blades: str = "all") -> bool:
        """Apply a fault now (vehicle time); False when out of range or the rotor already has
        one of that kind (the simulator would compound them; a label holds one per rotor)."""
        top = 0.30 if kind == "tip_loss" else 0.99
        if not 1 <= rotor <= self.frame.rotor_count or not 0.0 < severity <= top:
            log.warning("fault refused: rotor %s %s %s out of range", rotor, kind, severity)
            return False
        if any((f.rotor, f.kind) == (rotor, kind) for f in self.faults):
            log.warning("fault refused: rotor %s already has a %s fault", rotor, kind)
            return False
        self.src.inject(rotor, kind, severity, blades)
        self.faults.append(Fault(rotor, kind, severity, round(self.t_s, 3), blades))
        text = f"SIM_FDI: rotor {rotor} {kind} {severity:.3f}"
        log.info("%s at %.2f s", text, self.t_s)
        if self.writer is not None:
            self.writer.message(self.t_s, text)
        return True

    # -- outgoing -----------------------------------------------------------------------------
    def step(self, chunk: FlightTrace) -> None:
        """The simulator advanced: log the chunk, then send every stream that is due."""
        if self.writer is not None:  # the log is written once per vehicle second
            self._unlogged.append(chunk)
            if sum(len(c.t_s) for c in self._unlogged) >= self.src.rate_hz:
                self.flush_log()
        self.state = chunk
        self.t_s = float(chunk.t_s[-1])
        for name, interval in self.interval_s.items():
            if interval and self.t_s + 1e-9 >= self.next_s[name]:
                self._send(name)
                self.next_s[name] = max(self.next_s[name] + interval, self.t_s + 0.5 * interval)

    def flush_log(self) -> None:
        if self.writer is not None and self._unlogged:
            self.writer.write_trace(concat_traces(self._unlogged))
            self._unlogged = []

    def _send(self, name: str) -> None:
        if self.state is None:
            return
        try:
            getattr(self, "_send_" + name.lower())(self.state, -1)
        except OSError as exc:  # nobody listening yet (ICMP port unreachable on udpout)
            log.debug("send %s: %s", name, exc)

    def _ms(self) -> int:
        """time_boot_ms: the same boot clock as the log's TimeUS (``START_US`` + vehicle time)."""
        return (START_US + int(round(self.t_s * 1e6))) // 1000

    def _send_heartbeat(self, s: FlightTrace, i: int) -> None:
        armed = bool(s.armed[i])
        mav_type = MAV_TYPE_HEXAROTOR if self.frame.rotor_count == 6 else MAV_TYPE_QUADROTOR
        base = MODE_FLAGS | (MAV_MODE_FLAG_SAFETY_ARMED if armed else 0)
        status = MAV_STATE_ACTIVE if armed else MAV_STATE_STANDBY
        mode = s.modes[-1][1] if s.modes else COPTER_MODE_GUIDED
        self.mav.heartbeat_send(mav_type, MAV_AUTOPILOT_ARDUPILOTMEGA, base, mode, status)

    def _send_sys_status(self, s: FlightTrace, i: int) -> None:
        sensors = 0x0020_FC2F  # gyro, accel, mag, baro, GPS, AHRS, motor outputs, battery
        cap = self.params.get("BATT_CAPACITY", 3300.0)
        rem = int(np.clip(100.0 - s.battery_mah[i] / cap * 100.0, 0, 100))
        self.mav.sys_status_send(
            sensors,
            sensors,
            sensors,
            150,
            int(s.battery_v[i] * 1000),
            int(s.battery_a[i] * 100),
            rem,
            0,
            0,
            0,
            0,
            0,
            0,
        )

    def _send_attitude(self, s: FlightTrace, i: int) -> None:
        # the speeds are the filtered gyro, as ArduPilot's (the rates its log's RATE records),
        # not the true body rates: a vehicle's vibration is in them
        e, w = s.ekf_euler_rad[0, i], s.rates_meas_radps[i]
        yaw = math.remainder(float(e[2]), 2 * math.pi)
        self.mav.attitude_send(self._ms(), e[0], e[1], yaw, w[0], w[1], w[2])

    def _send_attitude_quaternion(self, s: FlightTrace, i: int) -> None:
        q = _quaternion(*s.ekf_euler_rad[0, i])
        w = s.rates_meas_radps[i]
        self.mav.attitude_quaternion_send(self._ms(), *q, w[0], w[1], w[2], [0.0] * 4)

    def _send_local_position_ned(self, s: FlightTrace, i: int) -> None:
        p, v = s.ekf_pos_ned_m[0, i], s.ekf_vel_ned_mps[0, i]
        self.mav.local_position_ned_send(self._ms(), p[0], p[1], p[2], v[0], v[1], v[2])

    def _send_global_position_int(self, s: FlightTrace, i: int) -> None:
        p, v = s.ekf_pos_ned_m[0, i], s.ekf_vel_ned_mps[0, i]
        lat = HOME_LAT_DEG + math.degrees(p[0] / 6378137.0)
        lon = HOME_LON_DEG + math.degrees(p[1] / (6378137.0 * math.cos(math.radians(HOME_LAT_DEG))))
        hdg = int(math.degrees(s.ekf_euler_rad[0, i, 2]) % 360.0 * 100)
        self.mav.global_position_int_send(
            self._ms(),
            int(lat * 1e7),
            int(lon * 1e7),
            int((HOME_ALT_M - p[2]) * 1000),
            int(-p[2] * 1000),
            int(v[0] * 100),
            int(v[1] * 100),
            int(v[2] * 100),
            hdg,
        )

    def _esc(self, s: FlightTrace, i: int, first: int) -> tuple[list[int], ...]:
        idx = [first + k for k in range(4)]
        n = self.frame.rotor_count
        rpm = [int(np.clip(s.esc_rpm[i, j], 0, 65535)) if j < n else 0 for j in idx]
        share = np.maximum(s.rotor_rpm[i], 0.0) ** 3
        amps = s.battery_a[i] * share / max(float(share.sum()), 1e-9)
        cur = [int(amps[j] * 100) if j < n else 0 for j in idx]
        volt = [int(s.battery_v[i] * 100) if j < n else 0 for j in idx]
        temp = [int(30 + amps[j] * 0.4) if j < n else 0 for j in idx]
        mah = [int(s.battery_mah[i] / n) if j < n else 0 for j in idx]
        self.esc_count = (self.esc_count + 1) & 0xFFFF
        return temp, volt, cur, mah, rpm, [self.esc_count] * 4

    def _send_esc_telemetry_1_to_4(self, s: FlightTrace, i: int) -> None:
        self.mav.esc_telemetry_1_to_4_send(*self._esc(s, i, 0))

    def _send_esc_telemetry_5_to_8(self, s: FlightTrace, i: int) -> None:
        self.mav.esc_telemetry_5_to_8_send(*self._esc(s, i, 4))

    def _send_servo_output_raw(self, s: FlightTrace, i: int) -> None:
        n = self.frame.rotor_count
        pwm = [int(round(s.pwm_us[i, j])) if j < n else 0 for j in range(16)]
        usec = (START_US + int(round(self.t_s * 1e6))) & 0xFFFFFFFF
        self.mav.servo_output_raw_send(usec, 0, *pwm)

    def _send_version(self) -> None:
        caps = 8192 | 4 | 128  # MAVLINK2, PARAM_FLOAT, SET_ATTITUDE_TARGET... as ArduPilot sets
        sw = (4 << 24) | (5 << 16) | (7 << 8) | 255  # 4.5.7 official
        self.mav.autopilot_version_send(
            caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0x1209, 0x5741, 0x46444953494C
        )


def _msg_id(name: str) -> int:
    from pymavlink.dialects.v20 import ardupilotmega as mav

    return int(getattr(mav, "MAVLINK_MSG_ID_" + name))


def _for_us(msg: Any, sysid: int) -> bool:
    target = getattr(msg, "target_system", 0)
    return target in (0, sysid)


def _text(raw: Any) -> str:
    s = raw.decode("utf-8", "replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return s.split("\0", 1)[0]


def _quaternion(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
