"""``fdi-monitor inspect`` in a subprocess: the real logs, small synthetic .bin files written here
(rpm, edge cases) and bad inputs (one-line error, exit code 2, no traceback, never a hang)."""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from _helpers import LOGS, flight_profile

from monitor.logs.dataflash import DataFlashWriter
from monitor.pipeline.timeline import NO_RPM_WARNING

BIN = Path(sys.executable).with_name("fdi-monitor")
TIMEOUT_S = 60


def run_inspect(path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    cmd = [str(BIN)] if BIN.exists() else [sys.executable, "-m", "monitor"]
    env = {k: v for k, v in os.environ.items() if not k.startswith("FDI_")}
    return subprocess.run(
        [*cmd, "inspect", str(path), *args],
        capture_output=True,
        text=True,
        timeout=TIMEOUT_S,
        env=env,
        check=False,
    )


def inspect_json(path: Path) -> dict[str, Any]:
    proc = run_inspect(path, "--json")
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    out: dict[str, Any] = json.loads(proc.stdout)
    return out


def assert_one_line_error(proc: subprocess.CompletedProcess[str], *words: str) -> None:
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("fdi-monitor: error:")]
    assert len(errors) == 1, proc.stderr
    for w in words:
        assert w.lower() in errors[0].lower(), errors[0]
    assert proc.stdout == ""


# -- real logs -----------------------------------------------------------------------------------


@pytest.mark.parametrize("name", sorted(LOGS))
def test_inspect_json_on_real_log(real_logs_dir: Path, name: str) -> None:
    exp = LOGS[name]
    rep = inspect_json(real_logs_dir / name)
    for key in ("frame", "rotor_count", "rotor_channel", "flight_s", "streams", "windows"):
        assert key in rep
    assert rep["frame"] == exp.frame
    assert (rep["frame_class"], rep["frame_type"]) == (exp.frame_class, exp.frame_type)
    assert rep["rotor_count"] == (6 if exp.frame.startswith("hexa") else 4)
    assert rep["rotor_channel"] == "pwm"
    assert any(w.startswith(NO_RPM_WARNING) for w in rep["warnings"])
    assert 0.35 * exp.duration_s <= rep["flight_s"] <= exp.duration_s + 1.0
    assert 8.5 <= rep["streams"]["attitude"] <= 10.5 and 8.5 <= rep["streams"]["ekf"] <= 10.5
    assert rep["windows"] > 0 and rep["firmware"]
    assert sum(s["states"] for s in rep["segments"]) == round(rep["flight_s"] * 10)
    noise = rep["noise"]
    assert noise["unit"] == "us" and noise["rotor_channel"] > 0
    if name.startswith("quad_"):  # real vehicles: their vibration steps the rates (2.0-5.3)
        assert noise["body_rates_deg_s"] >= 1.9, noise


def test_inspect_text_report(real_logs_dir: Path) -> None:
    proc = run_inspect(real_logs_dir / "hexax_rrc_sitl_m1m4_fail.bin")
    assert proc.returncode == 0, proc.stderr
    out = proc.stdout
    for line in (
        "firmware:      ArduCopter V4.2.0-dev",
        "frame:         hexa-cw-x (FRAME_CLASS 2, FRAME_TYPE 14)",
        "rotors:        6",
        "rotor channel: pwm",
        "windows:       ",
        "noise:         body rates ",
        NO_RPM_WARNING,
    ):
        assert line in out, out
    assert "XKF1 20.0" in out and "attitude 10.0" in out


# -- synthetic DataFlash logs --------------------------------------------------------------------


def write_bin(
    path: Path,
    duration_s: float = 30.0,
    rpm: bool = True,
    ekf: bool = True,
    esc_missing: int | None = None,
    nan_roll_at: float | None = None,
    backwards_at: float | None = None,
    frame: tuple[int, int] = (2, 1),
) -> Path:
    """A small ArduCopter-like log: ATT, RATE, XKF1 (two cores), RCOU, ESC, PARM, MSG, EV."""
    t = np.round(np.arange(0.05, duration_s, 0.1), 6)
    prof = [flight_profile(x, duration_s) for x in t]

    def col(key: str, scale: float = 1.0) -> np.ndarray:
        return np.array([p[key] * scale for p in prof])

    deg = 180.0 / math.pi
    roll = col("roll", deg)
    if nan_roll_at is not None:
        roll[np.searchsorted(t, nan_roll_at)] = math.nan
    t_us = (t * 1e6).astype(np.int64) + 1_000_000
    att_t = t_us.copy()
    if backwards_at is not None:
        i = int(np.searchsorted(t, backwards_at))
        att_t[i] = att_t[i - 2]  # time going backwards
    spin = col("spin")
    with DataFlashWriter(path, start_time_us=1_000_000) as w:
        w.add_format(64, "PARM", "QNf", "TimeUS,Name,Value")
        w.add_format(65, "MSG", "QZ", "TimeUS,Message")
        w.add_format(66, "EV", "QB", "TimeUS,Id")
        w.add_format(67, "ATT", "Qfff", "TimeUS,Roll,Pitch,Yaw")
        w.add_format(68, "RATE", "Qfff", "TimeUS,R,P,Y")
        w.add_format(69, "XKF1", "QBffffffffff", "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD")
        w.add_format(
            70, "RCOU", "Q" + "H" * 14, "TimeUS," + ",".join(f"C{i}" for i in range(1, 15))
        )
        w.add_format(71, "ESC", "QBf", "TimeUS,Instance,RPM")
        params = {"FRAME_CLASS": frame[0], "FRAME_TYPE": frame[1], "LOG_DISARMED": 0}
        params |= {f"SERVO{i}_FUNCTION": 32 + i for i in range(1, 7)}
        for k, (name, value) in enumerate(params.items()):
            w.write("PARM", 1_000_000 + k, name, float(value))
        w.write("MSG", 1_000_100, "ArduCopter V4.5.7 (synthetic)")
        w.write("EV", int(t_us[0] + 1_900_000), 10)
        w.write_many(
            "ATT",
            {
                "TimeUS": att_t,
                "Roll": roll,
                "Pitch": col("pitch", deg),
                "Yaw": col("yaw", deg) % 360,
            },
        )
        w.write_many(
            "RATE", {"TimeUS": t_us, "R": col("p", deg), "P": col("q", deg), "Y": col("r", deg)}
        )
        if ekf:
            for core in (0, 1):
                cols = {"TimeUS": t_us + 20_000 + core, "C": np.full(t.size, core)}
                cols |= {k.upper(): col(k) for k in ("pn", "pe", "pd", "vn", "ve", "vd")}
                w.write_many("XKF1", cols)
        pwm = 1000.0 + spin * (550.0 + 20.0 * np.sin(0.3 * t))
        w.write_many("RCOU", {"TimeUS": t_us + 40_000} | {f"C{i}": pwm for i in range(1, 7)})
        if rpm:
            for inst in range(6):
                if esc_missing == inst + 1:
                    continue
                rpm_v = spin * (5200.0 + 150.0 * np.sin(0.3 * t + inst))
                cols = {"TimeUS": t_us + 60_000 + inst, "Instance": np.full(t.size, inst)}
                w.write_many("ESC", cols | {"RPM": rpm_v})
    return path


def test_synthetic_rpm_log(tmp_path: Path) -> None:
    rep = inspect_json(write_bin(tmp_path / "rpm.bin"))
    assert rep["frame"] == "hexa-x" and rep["rotor_count"] == 6
    assert rep["rotor_channel"] == "rpm"
    assert rep["rotor_sources"] == [f"esc{i}.rpm" for i in range(1, 7)]
    assert not any(w.startswith(NO_RPM_WARNING) for w in rep["warnings"])
    assert 9.5 <= rep["streams"]["esc3"] <= 10.5
    assert 19.0 <= rep["flight_s"] <= 21.5  # take-off at 5 s, landing 4 s before the end
    assert rep["windows"] == round(rep["flight_s"] * 10) - 99


def test_synthetic_quad_cw_x(tmp_path: Path) -> None:
    rep = inspect_json(write_bin(tmp_path / "q.bin", frame=(1, 14), rpm=False))
    assert (rep["frame"], rep["rotor_count"], rep["rotor_channel"]) == ("quad-cw-x", 4, "pwm")
    assert rep["rotor_sources"] == [f"motors.c{i}" for i in range(1, 5)]


def test_missing_esc_instance_nan_and_time_backwards(tmp_path: Path) -> None:
    path = write_bin(tmp_path / "edge.bin", esc_missing=3, nan_roll_at=12.0, backwards_at=15.0)
    rep = inspect_json(path)
    assert rep["rotor_channel"] == "pwm"
    warning = next(w for w in rep["warnings"] if w.startswith(NO_RPM_WARNING))
    assert "esc3" in warning
    # the NaN roll and the ATT record going back in time are dropped and counted (by the reader
    # or by the pipeline), and the flight still gives windows
    assert rep["skipped_records"] + sum(rep["dropped"].values()) >= 2
    assert rep["windows"] > 0


def test_no_ekf_is_a_one_line_error(tmp_path: Path) -> None:
    assert_one_line_error(run_inspect(write_bin(tmp_path / "noekf.bin", ekf=False)), "EKF")


def test_unsupported_frame_is_a_one_line_error(tmp_path: Path) -> None:
    proc = run_inspect(write_bin(tmp_path / "tri.bin", frame=(7, 0)))
    assert_one_line_error(proc, "FRAME_CLASS=7")


# -- bad inputs ----------------------------------------------------------------------------------


def test_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.bin"
    path.write_bytes(b"")
    assert_one_line_error(run_inspect(path), "empty")


def test_random_bytes(tmp_path: Path) -> None:
    path = tmp_path / "random.bin"
    path.write_bytes(np.random.default_rng(7).integers(0, 256, 200_000, dtype=np.uint8).tobytes())
    assert_one_line_error(run_inspect(path))


def test_text_file_named_bin(tmp_path: Path) -> None:
    path = tmp_path / "notes.bin"
    path.write_text("this is not a DataFlash log\n" * 200)
    assert_one_line_error(run_inspect(path), "DataFlash")


def test_missing_file(tmp_path: Path) -> None:
    assert_one_line_error(run_inspect(tmp_path / "nope.bin"))


def test_truncated_real_log_warns_and_reports(real_logs_dir: Path, tmp_path: Path) -> None:
    data = (real_logs_dir / "quad_rrc_real_goodprop_hover_1.bin").read_bytes()
    path = tmp_path / "cut.bin"
    path.write_bytes(data[: int(len(data) * 0.6) + 7])  # cut in the middle of a record
    rep = inspect_json(path)
    assert any("truncat" in w for w in rep["warnings"])
    assert rep["frame"] == "quad-x" and rep["rotor_count"] == 4 and rep["windows"] > 0
    assert rep["flight_s"] < 68.0  # less than the whole log's flight


def test_log_cut_before_any_data(real_logs_dir: Path, tmp_path: Path) -> None:
    data = (real_logs_dir / "quad_rrc_real_goodprop_hover_1.bin").read_bytes()
    path = tmp_path / "head.bin"
    path.write_bytes(data[:3000])
    proc = run_inspect(path)
    assert "Traceback" not in proc.stderr
    assert_one_line_error(proc)
