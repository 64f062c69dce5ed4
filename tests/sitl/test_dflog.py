"""sitl.dflog: simulated flights as ArduCopter DataFlash logs that pymavlink's DFReader opens."""

from __future__ import annotations

import time
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader

from monitor.logs.dataflash import DataFlashLog
from monitor.pipeline.frames import frame_by_name
from sitl.dflog import FIRMWARE, START_US, LogRates, LogWriter, trace_slice, write_log
from sitl.trace import FlightTrace


def fabricated_trace(duration_s: float = 30.0, frame: str = "hexa-x", rate_hz: float = 100.0):
    """A FlightTrace with known, smooth signals (no physics): what the writer must reproduce."""
    n = int(round(duration_s * rate_hz))
    t = np.arange(n) / rate_hz
    rotors = frame_by_name(frame).rotor_count
    w = 2 * np.pi * 0.1
    euler = np.stack([0.05 * np.sin(w * t), 0.03 * np.cos(w * t), 1.0 + 0.2 * t / duration_s], 1)
    pos = np.stack([np.sin(w * t), 0.5 * t / duration_s, -2.0 + 0.1 * np.cos(w * t)], 1)
    vel = np.gradient(pos, axis=0) * rate_hz
    rpm = 5000.0 + 100.0 * np.arange(1, rotors + 1)[None, :] + 10.0 * np.sin(w * t)[:, None]
    armed = (t >= 1.0) & (t < duration_s - 1.0)
    return FlightTrace(
        frame=frame,
        rate_hz=rate_hz,
        t_s=t,
        pos_ned_m=pos,
        vel_ned_mps=vel,
        euler_rad=euler,
        rates_body_radps=np.gradient(euler, axis=0) * rate_hz,
        ekf_pos_ned_m=np.stack([pos, pos + 0.01]),
        ekf_vel_ned_mps=np.stack([vel, vel + 0.01]),
        ekf_euler_rad=np.stack([euler, euler + 0.001]),
        ekf_gyro_bias_radps=np.full((2, n, 3), 1e-3),
        des_euler_rad=euler * 1.1,
        des_rates_radps=np.zeros((n, 3)) + 0.01,
        rates_meas_radps=np.zeros((n, 3)) + 0.02,
        rate_out=np.tile([0.01, -0.02, 0.003, 0.45], (n, 1)),
        gyro_radps=np.zeros((n, 3)) + 0.002,
        accel_body_mps2=np.tile([0.1, -0.1, -9.81], (n, 1)),
        vibe_mps2=np.tile([0.5, 0.6, 0.7], (n, 1)),
        rotor_rpm=rpm,
        esc_rpm=np.round(rpm),
        pwm_us=1400.0 + 10.0 * np.arange(rotors)[None, :] + np.zeros((n, 1)),
        battery_v=np.linspace(16.4, 15.8, n),
        battery_a=np.full(n, 20.0),
        battery_mah=np.linspace(0.0, 20.0 * duration_s / 3.6, n),
        armed=armed,
        events=[(0.5, 15), (1.0, 10), (12.345, 28)],
        modes=[(0.0, 5), (2.0, 3)],
        params={"MOT_THST_HOVER": 0.42},
        label={},
    )


def _read_all(path: Path) -> dict[str, list]:
    df = DFReader.DFReader_binary(str(path))
    out: dict[str, list] = defaultdict(list)
    try:
        while (m := df.recv_msg()) is not None:
            out[m.get_type()].append(m)
    finally:
        df.close()
    return out


def test_log_opens_in_pymavlink_with_types_rates_and_values(tmp_path: Path) -> None:
    tr = fabricated_trace(30.0)
    path = write_log(
        tr, tmp_path / "f.bin", messages=[(5.0, "hello")], named_values=[(6.0, "X", 2)]
    )
    msgs = _read_all(path)
    span = 30.0
    # (records per second, streams): XKF per core (2), ESC per instance (6)
    expected = {
        "ATT": (10, 1),
        "RATE": (10, 1),
        "XKF1": (10, 2),
        "XKF4": (10, 2),
        "ESC": (10, 6),
        "RCOU": (10, 1),
        "BAT": (10, 1),
        "IMU": (25, 1),
        "VIBE": (10, 1),
    }
    for name, (hz, streams) in expected.items():
        assert len(msgs[name]) / streams == pytest.approx(hz * span, abs=1), name
    # per-core and per-instance structure
    assert sorted({m.C for m in msgs["XKF1"]}) == [0, 1]
    assert sorted({m.Instance for m in msgs["ESC"]}) == list(range(6))
    # values, converted as ArduPilot logs them
    att = msgs["ATT"][50]  # t = 5.0 s
    assert att.TimeUS == START_US + 5_000_000
    assert att.Roll == pytest.approx(np.degrees(0.05 * np.sin(2 * np.pi * 0.1 * 5.0)), abs=1e-4)
    assert 0.0 <= att.Yaw < 360.0 and att.AEKF == 3
    x0 = [m for m in msgs["XKF1"] if m.C == 0][50]
    assert x0.PN == pytest.approx(np.sin(2 * np.pi * 0.1 * 5.0), abs=1e-5)
    assert x0.Roll == pytest.approx(att.Roll, abs=0.006)  # centidegrees
    esc3 = [m for m in msgs["ESC"] if m.Instance == 2][100]
    assert esc3.RPM == pytest.approx(round(5300.0 + 10.0 * np.sin(2 * np.pi * 0.1 * 10.0)))
    assert msgs["RCOU"][0].C1 == 1400 and msgs["RCOU"][0].C6 == 1450 and msgs["RCOU"][0].C7 == 0
    assert msgs["IMU"][0].AccZ == pytest.approx(-9.81, abs=1e-5)
    params = {m.Name: m.Value for m in msgs["PARM"]}
    assert params["FRAME_CLASS"] == 2 and params["FRAME_TYPE"] == 1
    assert [params[f"SERVO{i}_FUNCTION"] for i in range(1, 8)] == [33, 34, 35, 36, 37, 38, 0]
    assert params["MOT_THST_HOVER"] == pytest.approx(0.42)
    texts = [m.Message for m in msgs["MSG"]]
    assert texts[0] == FIRMWARE and "simulated" in texts[0]
    assert "Frame: HEXA/X" in texts and "hello" in texts
    assert msgs["NVF"][0].Name == "X" and msgs["NVF"][0].Value == 2.0
    assert [m.Id for m in msgs["EV"]] == [15, 10, 28, 11]
    assert [m.ArmState for m in msgs["ARM"]] == [1, 0]
    assert [m.ModeNum for m in msgs["MODE"]] == [5, 3]


def test_records_are_in_time_order_and_units_are_declared(tmp_path: Path) -> None:
    path = write_log(fabricated_trace(5.0), tmp_path / "f.bin")
    log = DataFlashLog(path)
    assert log.warnings == [] and log.t0_us == START_US
    first = {n: int(log.offsets(n)[0]) for n in log.counts if "TimeUS" in log.formats[n].columns}
    order = sorted(first, key=first.get)
    times = np.concatenate([log.columns(n)["TimeUS"] for n in order])
    offsets = np.concatenate([log.offsets(n) for n in order])
    assert np.all(np.diff(times[np.argsort(offsets)].astype(np.int64)) >= 0)
    assert log.units("XKF1")["PN"] == ("m", 1.0)
    assert log.units("ESC")["RPM"][0] == "rpm"


def test_chunked_writing_equals_writing_at_once(tmp_path: Path) -> None:
    tr = fabricated_trace(4.0)
    whole = write_log(tr, tmp_path / "whole.bin").read_bytes()
    with LogWriter(tmp_path / "chunks.bin", tr.frame, tr.params) as w:
        for a in range(0, len(tr.t_s), 7):  # chunks that do not align with any logging rate
            w.write_trace(trace_slice(tr, a, a + 7))
    assert (tmp_path / "chunks.bin").read_bytes() == whole


def test_fast_rates_and_quad(tmp_path: Path) -> None:
    msgs = _read_all(
        write_log(fabricated_trace(2.0, "quad-x"), tmp_path / "q.bin", LogRates.fast())
    )
    assert len(msgs["ATT"]) == 200 and len(msgs["IMU"]) == 200
    assert sorted({m.Instance for m in msgs["ESC"]}) == [0, 1, 2, 3]
    assert "Frame: QUAD/X" in [m.Message for m in msgs["MSG"]]


def test_writing_30_s_is_fast(tmp_path: Path) -> None:
    tr = fabricated_trace(30.0)
    write_log(tr, tmp_path / "warm.bin")
    t0 = time.perf_counter()
    write_log(tr, tmp_path / "f.bin")
    assert time.perf_counter() - t0 < 0.1
