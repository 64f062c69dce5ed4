"""The decode table: units, primary EKF core, ESC instances, armed, batch == streaming, MAVLink."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from monitor.logs.dataflash import DataFlashLog, DataFlashWriter
from monitor.logs.decode import (
    MavClock,
    decode_log,
    decode_mavlink,
    iter_samples,
    samples_to_streams,
)
from monitor.logs.readers import iter_log_samples, load_log

T0_US = 50_000_000  # boot time of the first record
N = 40  # 10 Hz records


def _flight(path: Path, switch_at: int = 25, ekf: str = "XKF1") -> None:
    """A small ArduCopter-like log: two EKF cores whose primary switches from 0 to 1."""
    t = T0_US + 100_000 + np.arange(N, dtype=np.int64) * 100_000
    with DataFlashWriter(path, start_time_us=T0_US) as w:
        w.add_format(100, "ATT", "QccccCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw")
        w.add_format(101, "RATE", "Qfff", "TimeUS,R,P,Y")
        if ekf == "XKF1":
            w.add_format(
                102, "XKF1", "QBccCfffffff", "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD"
            )
            w.add_format(103, "XKF4", "QBb", "TimeUS,C,PI")
        else:  # ArduCopter 3.4: NKF1 without a core field
            w.add_format(102, "NKF1", "QccCfffffff", "TimeUS,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD")
        w.add_format(
            104, "ESC", "QBeeffcfcf", "TimeUS,Instance,RPM,RawRPM,Volt,Curr,Temp,CTot,MotTemp,Err"
        )
        w.add_format(105, "RCOU", "Q" + "H" * 14, ["TimeUS", *[f"C{k}" for k in range(1, 15)]])
        w.add_format(106, "EV", "QB", "TimeUS,Id")
        w.add_format(107, "PARM", "QNf", "TimeUS,Name,Value")
        w.add_format(108, "MSG", "QZ", "TimeUS,Message")
        w.write("MSG", T0_US, "ArduCopter V4.5.7 (deadbeef)")
        w.write("PARM", T0_US, "FRAME_CLASS", 2.0)
        w.write("PARM", T0_US, "FRAME_CLASS", 1.0)  # last value wins
        w.write("EV", int(t[0]), 10)
        for k in range(N):
            tk = int(t[k])
            w.write("ATT", tk, 0.0, 0.5 * k, 0.0, -0.25 * k, 0.0, (350.0 + 2.0 * k) % 360.0)
            w.write("RATE", tk, 1.0 * k, 2.0, -3.0)
            for core in (0, 1):
                if ekf == "XKF1":
                    w.write(
                        "XKF1",
                        tk + core,
                        core,
                        0,
                        0,
                        0,
                        0.1 * k,
                        0.0,
                        -0.5,
                        0.0,
                        100.0 * core + k,
                        1.0,
                        -2.0,
                    )
                    w.write("XKF4", tk + core, core, 0 if k < switch_at else 1)
                elif core == 0:
                    w.write("NKF1", tk, 0, 0, 0, 0.1 * k, 0.0, -0.5, 0.0, float(k), 1.0, -2.0)
            for inst in (0, 1, 2, 3, 4, 5):
                w.write("ESC", tk + 10, inst, 1000.0 * (inst + 1) + k, 0, 12.0, 3.0, 40.0, 0, 30, 0)
            w.write("RCOU", tk + 20, *[1100 + 10 * c + k for c in range(1, 15)])
        w.write("EV", int(t[-1]) + 50, 11)


def test_units_and_streams(tmp_path: Path) -> None:
    _flight(tmp_path / "f.bin")
    data = decode_log(DataFlashLog(tmp_path / "f.bin"))
    assert data.firmware == "ArduCopter V4.5.7 (deadbeef)"
    assert data.params == {"FRAME_CLASS": 1.0}
    att = data.streams["attitude"]
    assert att.t_s[0] == pytest.approx(0.1)  # seconds from the first record (the UNIT records)
    np.testing.assert_allclose(att.values["roll"], np.radians(0.5 * np.arange(N)), atol=1e-12)
    np.testing.assert_allclose(att.values["pitch"], np.radians(-0.25 * np.arange(N)), atol=1e-12)
    assert att.values["yaw"][0] == pytest.approx(math.radians(350.0))
    np.testing.assert_allclose(data.streams["rates"].values["p"], np.radians(np.arange(N)))
    assert sorted(k for k in data.streams if k.startswith("esc")) == [
        f"esc{i}" for i in range(1, 7)
    ]
    np.testing.assert_allclose(data.streams["esc3"].values["rpm"], 3000.0 + np.arange(N))
    assert data.streams["motors"].values["c14"][0] == 1100 + 140
    assert data.streams["armed"].values["armed"].tolist() == [1.0, 0.0]
    assert data.message_rates_hz["ATT"] == pytest.approx(10.0)
    assert data.message_counts["ESC"] == 6 * N and not data.warnings and data.skipped == 0


def test_ekf_follows_primary_core(tmp_path: Path) -> None:
    _flight(tmp_path / "f.bin", switch_at=25)
    ekf = decode_log(DataFlashLog(tmp_path / "f.bin")).streams["ekf"]
    # Per cycle ArduPilot writes XKF1 then XKF4 for core 0, then for core 1: the XKF4 of core 0
    # announcing the switch comes between the two XKF1, so that cycle gives both cores' samples.
    assert len(ekf) == N + 1
    pn = ekf.values["pn"]
    np.testing.assert_array_equal(pn[:26], np.arange(26.0))
    np.testing.assert_array_equal(pn[26:], 100.0 + np.arange(25, N))
    assert np.all(np.diff(ekf.t_s) > 0)
    np.testing.assert_allclose(ekf.values["vn"][:26], 0.1 * np.arange(26), rtol=1e-6)
    assert ekf.values["pd"][0] == -2.0


def test_nkf1_without_core(tmp_path: Path) -> None:
    _flight(tmp_path / "old.bin", ekf="NKF1")
    ekf = decode_log(DataFlashLog(tmp_path / "old.bin")).streams["ekf"]
    np.testing.assert_array_equal(ekf.values["pn"], np.arange(float(N)))


def test_streaming_equals_batch_synthetic(tmp_path: Path) -> None:
    _flight(tmp_path / "f.bin")
    df = DataFlashLog(tmp_path / "f.bin")
    batch = decode_log(df).streams
    samples = list(iter_samples(df))
    assert len(samples) == sum(len(s) for s in batch.values())
    streamed = samples_to_streams(samples)
    assert streamed.keys() == batch.keys()
    for name, s in batch.items():
        np.testing.assert_array_equal(streamed[name].t_s, s.t_s)
        for k, v in s.values.items():
            np.testing.assert_array_equal(streamed[name].values[k], v)


def test_streaming_equals_batch_real_log(real_logs_dir: Path) -> None:
    path = real_logs_dir / "hexax_rrc_sitl_m1m4_fail.bin"
    batch = load_log(path).streams
    streamed = samples_to_streams(list(iter_log_samples(path)))
    assert streamed.keys() == batch.keys()
    for name, s in batch.items():
        np.testing.assert_array_equal(streamed[name].t_s, s.t_s)
        for k, v in s.values.items():
            np.testing.assert_array_equal(streamed[name].values[k], v)


def _mav() -> mavlink.MAVLink:
    return mavlink.MAVLink(None, srcSystem=1, srcComponent=1)


def test_decode_mavlink_messages() -> None:
    clock = MavClock()
    att = mavlink.MAVLink_attitude_message(120_000, 0.1, -0.2, 3.0, 0.01, 0.02, -0.03)
    out = decode_mavlink(att, clock)
    assert [s.stream for s in out] == ["attitude", "rates"]
    assert out[0].t_s == 0.0 and out[0].values == pytest.approx(
        {"roll": 0.1, "pitch": -0.2, "yaw": 3.0}
    )
    assert out[1].values == pytest.approx({"p": 0.01, "q": 0.02, "r": -0.03})
    pos = mavlink.MAVLink_local_position_ned_message(120_500, 1.0, 2.0, -3.0, 0.5, 0.0, -0.1)
    (ekf,) = decode_mavlink(pos, clock)
    assert ekf.stream == "ekf" and ekf.t_s == pytest.approx(0.5)
    assert ekf.values == pytest.approx(
        {"pn": 1.0, "pe": 2.0, "pd": -3.0, "vn": 0.5, "ve": 0.0, "vd": -0.1}
    )
    esc = mavlink.MAVLink_esc_telemetry_5_to_8_message(
        [0] * 4, [0] * 4, [0] * 4, [0] * 4, [5000, 5100, 5200, 5300], [0] * 4
    )
    got = decode_mavlink(esc, clock)
    assert [(s.stream, s.values["rpm"], s.t_s) for s in got][0] == (
        "esc5",
        5000.0,
        pytest.approx(0.5),
    )
    assert [s.stream for s in got] == ["esc5", "esc6", "esc7", "esc8"]
    servo = mavlink.MAVLink_servo_output_raw_message(121_000_000, 0, *range(1500, 1516))
    (mot,) = decode_mavlink(servo, clock)
    assert (
        mot.values["c1"] == 1500.0 and mot.values["c16"] == 1515.0 and mot.t_s == pytest.approx(1.0)
    )
    hb = mavlink.MAVLink_heartbeat_message(13, 3, 128 | 81, 5, 4, 3)
    armed, vehicle = decode_mavlink(hb, clock)
    assert armed.values == {"armed": 1.0} and vehicle.values == {"mav_type": 13.0}
    gcs = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)
    assert decode_mavlink(gcs, clock) == []
    sys_status = mavlink.MAVLink_sys_status_message(0, 0, 0, 0, 12600, -1, 80, 0, 0, 0, 0, 0, 0)
    (bat,) = decode_mavlink(sys_status, clock)
    assert bat.values["voltage_v"] == pytest.approx(12.6) and math.isnan(bat.values["current_a"])
    assert decode_mavlink(mavlink.MAVLink_vfr_hud_message(0, 0, 0, 0, 0, 0), clock) == []


def test_mavclock_reboot_wrap_and_drops() -> None:
    clock = MavClock()
    assert clock.from_boot_ms(10_000) == 0.0
    assert clock.from_boot_ms(12_000) == pytest.approx(2.0)
    assert clock.from_boot_ms(1_000) == pytest.approx(2.0)  # reboot: log time goes on
    assert clock.reboots == 1
    assert clock.from_boot_ms(1_500) == pytest.approx(2.5)
    wrap = MavClock()
    wrap.from_boot_ms(4_294_000)  # 71.5 min after boot, just before time_usec wraps (71.58 min)
    assert wrap.from_usec32((4_295_000_000) % 2**32) == pytest.approx(1.0, abs=1e-6)
    att = mavlink.MAVLink_attitude_message(13_000, math.nan, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert [s.stream for s in decode_mavlink(att, clock)] == ["rates"]  # NaN attitude dropped
    old = mavlink.MAVLink_local_position_ned_message(1_600, 0, 0, 0, 0, 0, 0)
    assert len(decode_mavlink(old, clock)) == 1
    older = mavlink.MAVLink_local_position_ned_message(1_550, 0, 0, 0, 0, 0, 0)
    assert decode_mavlink(older, clock) == []  # back in time within its stream
    assert clock.dropped == 2


def test_tlog_matches_messages(tmp_path: Path) -> None:
    """A .tlog (8-byte timestamp + packet) goes through pymavlink and the same decode table."""
    mav = _mav()
    path = tmp_path / "flight.tlog"
    with path.open("wb") as fh:
        for k in range(30):
            t_ms = 5_000 + 100 * k
            msgs = [
                mavlink.MAVLink_heartbeat_message(13, 3, 128, 5, 4, 3),
                mavlink.MAVLink_attitude_message(t_ms, 0.01 * k, 0.0, 1.0, 0.0, 0.0, 0.1),
                mavlink.MAVLink_local_position_ned_message(t_ms, 0.2 * k, 0.0, -5.0, 2.0, 0.0, 0.0),
                mavlink.MAVLink_servo_output_raw_message(t_ms * 1000, 0, *([1500 + k] * 16)),
                mavlink.MAVLink_param_value_message(b"FRAME_CLASS", 2.0, 9, 1000, 0),
            ]
            if k == 0:
                msgs.append(mavlink.MAVLink_statustext_message(6, b"ArduCopter V4.5.7 (deadbeef)"))
            for m in msgs:
                fh.write(struct.pack(">Q", 1_700_000_000_000_000 + t_ms * 1000) + m.pack(mav))
    data = load_log(path)
    assert data.firmware == "ArduCopter V4.5.7 (deadbeef)" and data.params["FRAME_CLASS"] == 2.0
    np.testing.assert_allclose(data.streams["ekf"].values["pn"], 0.2 * np.arange(30), rtol=1e-6)
    np.testing.assert_allclose(data.streams["ekf"].t_s, 0.1 * np.arange(30), atol=1e-9)
    np.testing.assert_allclose(data.streams["motors"].values["c3"], 1500.0 + np.arange(30))
    assert data.streams["armed"].values["armed"].min() == 1.0
    assert data.message_counts["ATTITUDE"] == 30 and data.skipped == 0
    streamed = samples_to_streams(list(iter_log_samples(path)))
    np.testing.assert_array_equal(
        streamed["attitude"].values["roll"], data.streams["attitude"].values["roll"]
    )
