"""Test peers for the daemon: a small MAVLink vehicle over real UDP, and process helpers.

``FakeVehicle`` is a hexacopter hovering in place that streams what ArduPilot streams (HEARTBEAT,
ATTITUDE, LOCAL_POSITION_NED, ESC_TELEMETRY_1_TO_4/5_TO_8, SERVO_OUTPUT_RAW, SYS_STATUS) with
vehicle timestamps at ``speed`` times real time, and records what it receives. A rotor's RPM
rises by ``fault_rpm_ratio`` from ``fault_onset_s``: with ``training.fixtures.make_test_model``'s
tiny model that reads as a damaged rotor. ``blackout`` (vehicle-time interval) drops everything in
both directions, like a radio link loss.
"""

from __future__ import annotations

import itertools
import math
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mav2

ROOT = Path(__file__).resolve().parents[2]
BIN = ROOT / ".venv" / "bin"


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass
class Received:
    named: list[tuple[float, str, float]] = field(default_factory=list)  # (vehicle t, name, value)
    texts: list[tuple[float, int, str]] = field(default_factory=list)  # (vehicle t, severity, text)
    heartbeats: list[tuple[float, int, int, int]] = field(
        default_factory=list
    )  # t, sys, comp, type
    intervals: list[tuple[float, int, float]] = field(default_factory=list)  # t, msg id, us
    named_rx: list[tuple[float, int, str]] = field(default_factory=list)  # perf_counter, boot ms
    ids: set[tuple[int, int]] = field(default_factory=set)  # (msg id, COMMAND_LONG command or -1)


class FakeVehicle:
    def __init__(
        self,
        target_port: int,
        *,
        speed: float = 5.0,
        duration_s: float = 40.0,
        fault_rotor: int = 0,
        fault_rpm_ratio: float = 0.03,
        fault_onset_s: float = 20.0,
        blackout: tuple[float, float] | None = None,
        system_id: int = 1,
        rate_hz: float = 10.0,
        boot_offset_s: float = 12.3,
        reboot_at_s: float | None = None,
        nan_rates_at_s: float | None = None,
        mav_type: int = mav2.MAV_TYPE_HEXAROTOR,
        esc_telemetry: bool = True,
        esc_blackout: tuple[float, float] | None = None,
        params: dict[str, float] | None = None,
        signing_key: bytes | None = None,
    ) -> None:
        self.target = ("127.0.0.1", target_port)
        self.speed, self.duration_s = speed, duration_s
        self.fault_rotor, self.fault_ratio, self.fault_onset_s = (
            fault_rotor,
            fault_rpm_ratio,
            fault_onset_s,
        )
        self.blackout = blackout
        self.rate_hz = rate_hz
        self.boot_offset_s = boot_offset_s
        self.reboot_at_s = reboot_at_s
        self.nan_rates_at_s = nan_rates_at_s  # ATTITUDE's roll rate NaN from then on
        self.mav_type = mav_type
        self.esc_telemetry = esc_telemetry
        self.esc_blackout = esc_blackout  # vehicle-time interval without ESC telemetry
        self.params = params or {}  # answered to PARAM_REQUEST_READ (none: no answer)
        self._replies: list[mav2.MAVLink_message] = []
        self._replies_lock = threading.Lock()
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.mav = mav2.MAVLink(None, system_id, 1)
        self.mav.robust_parsing = True
        if signing_key is not None:  # sign what it sends, as ArduPilot with signing set up
            self.mav.signing.secret_key = signing_key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.link_id = 0
            self.mav.signing.timestamp = int((time.time() - 1420070400) * 100_000)
        self.rx = mav2.MAVLink(None, 255, 0)
        self.rx.robust_parsing = True
        self.got = Received()
        self.frames_v2 = 0
        self.frames_signed = 0
        self.t_s = 0.0
        self.sent = 0
        self._stop = threading.Event()
        self._rx_stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="fake-vehicle", daemon=True)
        self.send_times: dict[int, float] = {}  # time_boot_ms -> perf_counter, last message sent

    def start(self) -> FakeVehicle:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(5.0)
        self._rx_stop.set()
        self.sock.close()

    def join(self, timeout: float) -> None:
        self._thread.join(timeout)

    @property
    def done(self) -> bool:
        return not self._thread.is_alive()

    def _dark(self, t: float) -> bool:
        return self.blackout is not None and self.blackout[0] <= t < self.blackout[1]

    def _send(self, msg: mav2.MAVLink_message, t: float) -> None:
        if self._dark(t):
            return
        self.sock.sendto(msg.pack(self.mav), self.target)
        self.sent += 1

    def rpm(self, t: float) -> list[float]:
        base = [5000.0 + 7.0 * math.sin(0.7 * t + k) for k in range(6)]
        if self.fault_rotor and t >= self.fault_onset_s:
            base[self.fault_rotor - 1] *= 1.0 + self.fault_ratio
        return base

    def boot_ms(self, t: float) -> int:
        """Milliseconds since the (simulated) boot; a reboot starts them again from 1 s."""
        if self.reboot_at_s is not None and t >= self.reboot_at_s:
            return int((t - self.reboot_at_s + 1.0) * 1000)
        return int((t + self.boot_offset_s) * 1000)

    def _roll_rate(self, t: float) -> float:
        if self.nan_rates_at_s is not None and t >= self.nan_rates_at_s:
            return math.nan
        return 0.001 + 1e-4 * math.sin(3.1 * t)

    def _messages(self, k: int, t: float) -> list[mav2.MAVLink_message]:
        boot_ms = self.boot_ms(t)
        roll = 0.01 * math.sin(0.5 * t)
        pitch = 0.01 * math.cos(0.4 * t)
        yaw = 0.3 + 0.001 * t
        rpm = self.rpm(t)
        pwm = [int(1550 + (r - 5000.0) * 0.1) for r in rpm]
        out = [
            mav2.MAVLink_attitude_message(  # body rates never exactly still, as a real gyro
                boot_ms, roll, pitch, yaw, self._roll_rate(t), -0.002, 0.0005
            ),
            mav2.MAVLink_local_position_ned_message(
                boot_ms, 0.02 * math.sin(0.3 * t), 0.01 * math.cos(0.2 * t), -5.0, 0.0, 0.0, 0.0
            ),
            mav2.MAVLink_esc_telemetry_1_to_4_message(
                [20] * 4, [1600] * 4, [500] * 4, [0] * 4, [int(r) for r in rpm[:4]], [k % 65535] * 4
            ),
            mav2.MAVLink_esc_telemetry_5_to_8_message(
                [20] * 4,
                [1600] * 4,
                [500] * 4,
                [0] * 4,
                [int(r) for r in rpm[4:]] + [0, 0],
                [k % 65535] * 4,
            ),
            mav2.MAVLink_servo_output_raw_message(
                (boot_ms * 1000) % 2**32, 0, *pwm, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0
            ),
        ]
        esc_dark = (
            self.esc_blackout is not None and self.esc_blackout[0] <= t < self.esc_blackout[1]
        )
        if not self.esc_telemetry or esc_dark:
            out = [m for m in out if not m.get_type().startswith("ESC_TELEMETRY")]
        if k % int(self.rate_hz) == 0:
            out.insert(
                0,
                mav2.MAVLink_heartbeat_message(
                    self.mav_type,
                    mav2.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    mav2.MAV_MODE_FLAG_SAFETY_ARMED | mav2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                    5,
                    mav2.MAV_STATE_ACTIVE,
                    3,
                ),
            )
            out.append(
                mav2.MAVLink_sys_status_message(0, 0, 0, 500, 16000, 1200, 80, 0, 0, 0, 0, 0, 0)
            )
        return out

    def _receive_loop(self) -> None:
        """Blocking receiver thread: records what the companion sends, with arrival times."""
        self.sock.settimeout(0.05)
        while not self._rx_stop.is_set():
            try:
                data = self.sock.recv(65536)
            except TimeoutError:
                continue
            except OSError:
                return
            now, t = time.perf_counter(), self.t_s
            if self._dark(t):
                continue
            if len(data) > 2 and data[0] == 0xFD:
                self.frames_v2 += 1
                self.frames_signed += bool(data[2] & 0x01)  # MAVLINK_IFLAG_SIGNED
            for m in self.rx.parse_buffer(data) or []:
                kind = m.get_type()
                self.got.ids.add((m.get_msgId(), int(getattr(m, "command", -1))))
                if kind == "NAMED_VALUE_FLOAT":
                    name = m.name if isinstance(m.name, str) else m.name.decode()
                    self.got.named.append((t, name.rstrip("\x00"), float(m.value)))
                    self.got.named_rx.append((now, int(m.time_boot_ms), name.rstrip("\x00")))
                elif kind == "STATUSTEXT":
                    text = m.text if isinstance(m.text, str) else m.text.decode()
                    self.got.texts.append((t, int(m.severity), text.rstrip("\x00")))
                elif kind == "HEARTBEAT":
                    self.got.heartbeats.append(
                        (t, m.get_srcSystem(), m.get_srcComponent(), int(m.type))
                    )
                elif kind == "COMMAND_LONG" and m.command == mav2.MAV_CMD_SET_MESSAGE_INTERVAL:
                    self.got.intervals.append((t, int(m.param1), float(m.param2)))
                elif kind == "PARAM_REQUEST_READ":
                    pid = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
                    name = pid.rstrip("\x00")
                    if name in self.params:
                        names = sorted(self.params)
                        reply = mav2.MAVLink_param_value_message(
                            name.encode(),
                            self.params[name],
                            mav2.MAV_PARAM_TYPE_REAL32,
                            len(names),
                            names.index(name),
                        )
                        with self._replies_lock:  # sent from the sending thread
                            self._replies.append(reply)

    def _run(self) -> None:
        rx = threading.Thread(target=self._receive_loop, name="fake-vehicle-rx", daemon=True)
        rx.start()
        period = 1.0 / self.rate_hz
        wall0 = time.perf_counter()
        k = 0
        while not self._stop.is_set():
            t = k * period + 0.003
            if t > self.duration_s:
                break
            wait = wall0 + t / self.speed - time.perf_counter()
            if wait > 0:
                self._stop.wait(wait)
            self.t_s = t
            with self._replies_lock:
                replies, self._replies = self._replies, []
            for m in [*replies, *self._messages(k, t)]:
                self._send(m, t)
            self.send_times[self.boot_ms(t)] = time.perf_counter()
            k += 1
        self._stop.wait(0.5)
        self._rx_stop.set()
        rx.join(1.0)


def start_monitor(args: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[str]:
    """``fdi-monitor ARGS`` in a subprocess. Unless ``env`` names its own NOTIFY_SOCKET, the
    daemon gets one here, so :func:`wait_ready` can wait for its READY=1 (systemd's protocol)."""
    full_env = {k: v for k, v in os.environ.items() if not k.startswith(("FDI_", "NOTIFY_"))}
    full_env.update(env or {})
    sock: socket.socket | None = None
    if "NOTIFY_SOCKET" not in full_env:
        sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
        path = f"\0fdi-test-{os.getpid()}-{next(_NOTIFY_IDS)}"  # abstract: nothing to clean up
        sock.bind(path)
        full_env["NOTIFY_SOCKET"] = "@" + path[1:]
    p = subprocess.Popen(
        [str(BIN / "fdi-monitor"), *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=full_env,
        cwd=ROOT,
    )
    _NOTIFY[p.pid] = sock
    return p


_NOTIFY: dict[int, socket.socket | None] = {}
_NOTIFY_IDS = itertools.count()


def wait_ready(p: subprocess.Popen[str], timeout_s: float = 30.0) -> None:
    """Until the daemon says READY=1 (it listens, its models are open), or it exits."""
    sock = _NOTIFY.get(p.pid)
    if sock is None:
        return
    until = time.monotonic() + timeout_s
    while time.monotonic() < until and p.poll() is None:
        sock.settimeout(0.2)
        try:
            if "READY=1" in sock.recv(4096).decode().splitlines():
                return
        except TimeoutError:
            continue
    raise AssertionError(f"fdi-monitor not ready within {timeout_s} s (exit code {p.poll()})")


def wait_udp_bound(port: int, timeout_s: float = 30.0) -> None:
    """Until some process has bound UDP ``port`` on 127.0.0.1 (our own bind then fails)."""
    until = time.monotonic() + timeout_s
    while time.monotonic() < until:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            try:
                s.bind(("127.0.0.1", port))
            except OSError:
                return
        time.sleep(0.05)  # a poll interval, not a wait for the process
    raise AssertionError(f"nothing bound udp 127.0.0.1:{port} within {timeout_s} s")


def stop_process(p: subprocess.Popen[str], timeout: float = 5.0) -> tuple[int, str, str, float]:
    """SIGTERM, then wait; returns (rc, stdout, stderr, seconds to exit)."""
    t0 = time.monotonic()
    if p.poll() is None:
        p.send_signal(signal.SIGTERM)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        p.kill()
        out, err = p.communicate()
    sock = _NOTIFY.pop(p.pid, None)
    if sock is not None:
        sock.close()
    return p.returncode, out, err, time.monotonic() - t0


def python() -> str:
    return sys.executable
