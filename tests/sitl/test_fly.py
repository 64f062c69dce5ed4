"""sitl.fly: ``fdi-sitl fly`` as a live vehicle on 127.0.0.1 (real UDP, real pymavlink and MAVSDK)."""

from __future__ import annotations

import json
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink import DFReader
from pymavlink.dialects.v20 import ardupilotmega as mav2

from monitor.logs.dataflash import DataFlashLog
from sitl.dflog import START_US

ROOT = Path(__file__).resolve().parents[2]
BOOT_MS = START_US // 1000


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _fly(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "sitl", "fly", *args],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


class _Gcs:
    """A ground station on a plain UDP socket with pymavlink's sans-IO MAVLink 2 codec."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.2)
        self.port = int(self.sock.getsockname()[1])
        self.peer: tuple[str, int] | None = None
        self.mav = mav2.MAVLink(self, srcSystem=255, srcComponent=190)
        self.mav.robust_parsing = True
        self.msgs: list[Any] = []

    def write(self, buf: bytes) -> None:  # pymavlink's send path
        assert self.peer is not None
        self.sock.sendto(buf, self.peer)

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, self.peer = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            self.msgs += [
                m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"
            ]

    def of(self, kind: str) -> list[Any]:
        return [m for m in self.msgs if m.get_type() == kind]

    def close(self) -> None:
        self.sock.close()


def test_fly_streams_to_pymavlink_and_logs_what_it_receives(tmp_path: Path) -> None:
    gcs = _Gcs()
    log_path = tmp_path / "vehicle.bin"
    proc = _fly(
        "--connect",
        f"udpout:127.0.0.1:{gcs.port}",
        "--speed",
        "10",
        "--duration",
        "16",
        "--log",
        str(log_path),
        "--fault",
        "2:0.1@5",
    )
    try:
        deadline = time.monotonic() + 30
        while not gcs.of("HEARTBEAT") and time.monotonic() < deadline:
            gcs.pump(0.2)
        assert gcs.of("HEARTBEAT"), "no heartbeat from fdi-sitl fly"
        while max((m.time_boot_ms for m in gcs.of("ATTITUDE")), default=0) < BOOT_MS + 4000:
            assert time.monotonic() < deadline and proc.poll() is None
            gcs.pump(0.1)  # 4 s of vehicle time at 10 Hz before the interval changes
        gcs.mav.statustext_send(6, b"hello from test")
        gcs.mav.named_value_float_send(1234, b"FDI_R1", 12.5)
        gcs.mav.param_request_read_send(1, 1, b"FRAME_CLASS", -1)
        gcs.mav.param_set_send(1, 1, b"SIM_FDI_ROTOR", float("nan"), 9)  # refused, no crash
        gcs.mav.command_long_send(1, 1, 31010, 0, float("nan"), 0.1, 0, 0, 0, 0, 0)
        gcs.mav.param_set_send(1, 1, b"SIM_FDI_ROTOR", 4, 9)
        gcs.mav.param_set_send(1, 1, b"SIM_FDI_SEV", 0.15, 9)
        gcs.mav.command_long_send(1, 1, 31010, 0, 5, 0.08, 0, 0, 0, 0, 0)  # tip loss on motor 5
        gcs.mav.command_long_send(1, 1, 511, 0, 30, 500_000, 0, 0, 0, 0, 0)  # ATTITUDE at 2 Hz
        gcs.pump(1.0)
        deadline = time.monotonic() + 30
        while proc.poll() is None and time.monotonic() < deadline:
            gcs.pump(0.2)
        gcs.pump(0.2)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate()
        gcs.close()
    assert proc.returncode == 0, err
    hb = gcs.of("HEARTBEAT")
    assert {m.type for m in hb} == {mav2.MAV_TYPE_HEXAROTOR}
    assert {m.autopilot for m in hb} == {mav2.MAV_AUTOPILOT_ARDUPILOTMEGA}
    assert any(m.base_mode & mav2.MAV_MODE_FLAG_SAFETY_ARMED for m in hb)
    att = gcs.of("ATTITUDE")
    t_ms = [m.time_boot_ms for m in att]
    assert t_ms == sorted(t_ms) and t_ms[0] >= BOOT_MS  # the boot clock of the log's TimeUS
    assert t_ms[-1] - BOOT_MS > 15_000  # vehicle time, not wall time
    gaps = [b - a for a, b in zip(t_ms, t_ms[1:], strict=False)]
    switch = next(i for i, g in enumerate(gaps) if g > 150)  # SET_MESSAGE_INTERVAL took effect
    assert switch > 20 and max(gaps[:switch]) <= 150  # 10 Hz before
    assert len(gaps) - switch > 20 and min(gaps[switch + 1 :]) >= 400  # 2 Hz after
    assert gcs.of("LOCAL_POSITION_NED") and gcs.of("GLOBAL_POSITION_INT") and gcs.of("SYS_STATUS")
    esc = gcs.of("ESC_TELEMETRY_1_TO_4")
    assert esc and max(max(m.rpm) for m in esc) > 1000
    assert max(max(m.rpm[:2]) for m in gcs.of("ESC_TELEMETRY_5_TO_8")) > 1000
    servo = gcs.of("SERVO_OUTPUT_RAW")
    assert servo and max(m.servo1_raw for m in servo) > 1100 and servo[-1].servo7_raw == 0
    frame_class = [m for m in gcs.of("PARAM_VALUE") if m.param_id == "FRAME_CLASS"]
    assert frame_class and frame_class[0].param_value == 2.0
    assert any(m.command == 511 and m.result == 0 for m in gcs.of("COMMAND_ACK"))
    acks = [m.result for m in gcs.of("COMMAND_ACK") if m.command == 31010]
    assert acks == [2, 0]  # the NaN one denied, the good one accepted
    # the vehicle's own log: what the companion sent, and the injected fault
    df = DFReader.DFReader_binary(str(log_path))
    texts, nvf = [], []
    while (m := df.recv_match(type=["MSG", "NVF"])) is not None:
        (texts.append(m.Message) if m.get_type() == "MSG" else nvf.append((m.Name, m.Value)))
    df.close()
    assert "SRC=255/190:hello from test" in texts
    assert ("FDI_R1", 12.5) in nvf
    assert any(t.startswith("SIM_FDI: rotor 4 tip_loss 0.150") for t in texts)
    assert any(t.startswith("SIM_FDI: rotor 5 tip_loss 0.080") for t in texts)
    assert not DataFlashLog(log_path).truncated
    label = json.loads(log_path.with_suffix(".json").read_text())
    faults = {f["rotor"]: f for f in label["faults"]}
    assert faults[2]["onset_s"] == 5.0 and faults[2]["severity"] == 0.1
    assert faults[4]["severity"] == 0.15 and 4.0 < faults[4]["onset_s"] < 16.0
    assert faults[5]["severity"] == 0.08 and faults[5]["onset_s"] >= faults[4]["onset_s"]


def test_quad_sigterm_exits_cleanly_and_keeps_real_time(tmp_path: Path) -> None:
    gcs = _Gcs()
    log_path = tmp_path / "v.bin"
    proc = _fly(
        "--connect", f"udpout:127.0.0.1:{gcs.port}", "--log", str(log_path), "--frame", "quad-x"
    )
    try:
        deadline = time.monotonic() + 30
        while not gcs.of("HEARTBEAT") and time.monotonic() < deadline:
            gcs.pump(0.2)
        t0 = time.monotonic()
        gcs.pump(1.5)
        gcs.mav.param_request_list_send(1, 1)
        gcs.mav.request_data_stream_send(1, 1, 6, 0, 0)  # stop the POSITION group
        stopped_ms = max(m.time_boot_ms for m in gcs.of("ATTITUDE"))
        gcs.pump(1.0)
        restart_ms = max(m.time_boot_ms for m in gcs.of("ATTITUDE"))
        gcs.mav.request_data_stream_send(1, 1, 6, 5, 1)  # and start it again at 5 Hz
        gcs.pump(1.2)
        wall = time.monotonic() - t0
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=5)
    finally:
        if proc.poll() is None:
            proc.kill()
        _, err = proc.communicate()
        gcs.close()
    assert proc.returncode == 0, err
    assert {m.type for m in gcs.of("HEARTBEAT")} == {mav2.MAV_TYPE_QUADROTOR}
    assert gcs.of("ESC_TELEMETRY_1_TO_4") and not gcs.of("ESC_TELEMETRY_5_TO_8")
    params = {m.param_id: m for m in gcs.of("PARAM_VALUE")}
    assert len(params) == next(iter(params.values())).param_count  # the whole list arrived
    assert params["FRAME_CLASS"].param_value == 1 and params["FRAME_TYPE"].param_value == 1
    assert [params[f"SERVO{i}_FUNCTION"].param_value for i in range(1, 6)] == [33, 34, 35, 36, 0]
    pos_ms = [m.time_boot_ms for m in gcs.of("LOCAL_POSITION_NED")]
    assert not [t for t in pos_ms if stopped_ms + 300 < t <= restart_ms]  # stopped
    resumed = [t for t in pos_ms if t > restart_ms]
    assert len(resumed) >= 4, resumed
    assert min(b - a for a, b in zip(resumed, resumed[1:], strict=False)) >= 150  # at 5 Hz
    t_ms = [m.time_boot_ms for m in gcs.of("ATTITUDE")]
    assert t_ms[-1] > stopped_ms + 600  # the other streams go on
    vehicle = (t_ms[-1] - t_ms[0]) / 1000.0
    assert vehicle == pytest.approx(wall, abs=0.4)  # speed 1: vehicle time keeps wall time
    lag = re.search(r"max lag ([0-9.]+) ms", err)
    assert lag and float(lag.group(1)) < 250.0, err  # the physics never falls behind
    log = DataFlashLog(log_path)
    assert not log.truncated and log.counts["ATT"] > 10


def test_mavsdk_sees_a_vehicle() -> None:
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.telemetry.telemetry import Telemetry

    port = _free_udp_port()
    proc = _fly("--connect", f"udpout:127.0.0.1:{port}", "--speed", "2", "--duration", "60")
    m = mavsdk.Mavsdk(
        mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION)
    )
    got: dict[str, Any] = {}
    lock = threading.Lock()

    def keep(name: str) -> Any:
        def cb(value: Any, *_: Any) -> None:
            with lock:
                got.setdefault(name, value)

        return cb

    try:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") is not None
        system = m.first_autopilot(20.0)
        assert system is not None, "MAVSDK found no autopilot"
        assert system.is_connected()
        telemetry = Telemetry(system)
        telemetry.subscribe_attitude_euler(keep("attitude"))
        telemetry.subscribe_position_velocity_ned(keep("position_ned"))
        telemetry.subscribe_position(keep("position"))
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with lock:
                if {"attitude", "position_ned", "position"} <= set(got):
                    break
            time.sleep(0.1)
        telemetry.destroy()
    finally:
        m.destroy()
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        finally:
            if proc.poll() is None:
                proc.kill()
            proc.communicate()
    assert {"attitude", "position_ned", "position"} <= set(got), got
    assert -180.0 <= got["attitude"].yaw_deg <= 360.0
    assert got["position"].latitude_deg == pytest.approx(-35.363, abs=0.01)
