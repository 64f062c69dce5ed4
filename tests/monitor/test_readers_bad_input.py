"""Bad input never crashes or hangs a reader: a one-line LogFormatError, or a counted, logged skip.

Each case is a small synthetic log made with ``DataFlashWriter``; ``fdi-monitor inspect`` is run
on them in a subprocess only where ``monitor/inspect.py`` exists (another module's command)."""

from __future__ import annotations

import logging
import os
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from monitor.errors import LogFormatError
from monitor.logs.dataflash import DataFlashLog, DataFlashWriter
from monitor.logs.decode import decode_log
from monitor.logs.logdata import LogData
from monitor.logs.readers import iter_log_samples, load_log

ROOT = Path(__file__).resolve().parents[2]
N = 60


def _log(
    path: Path,
    *,
    ekf: bool = True,
    esc_instances: tuple[int, ...] = (0, 1, 2, 3),
    nan_at: int | None = None,
    back_at: int | None = None,
) -> Path:
    """A 6 s quad log at 10 Hz; options remove or spoil one thing."""
    t = 1_000_000 + np.arange(N, dtype=np.int64) * 100_000
    if back_at is not None:
        t[back_at] -= 250_000  # this ATT/RATE/... record claims an earlier time
    roll = np.linspace(-5.0, 5.0, N)
    pn = np.linspace(0.0, 3.0, N, dtype=np.float32)
    if nan_at is not None:
        pn[nan_at] = np.nan
    with DataFlashWriter(path, start_time_us=1_000_000) as w:
        w.add_format(100, "ATT", "QccC", "TimeUS,Roll,Pitch,Yaw", units="sddh", mults="FBBB")
        w.add_format(101, "XKF1", "QBffffff", "TimeUS,C,PN,PE,PD,VN,VE,VD")
        w.add_format(102, "ESC", "QBf", "TimeUS,Instance,RPM")
        w.add_format(103, "RCOU", "QHHHH", "TimeUS,C1,C2,C3,C4")
        w.add_format(104, "PARM", "QNf", "TimeUS,Name,Value")
        w.write("PARM", 1_000_000, "FRAME_CLASS", 1.0)
        for k in range(N):
            w.write("ATT", int(t[k]), float(roll[k]), 0.0, 90.0)
            if ekf:
                w.write("XKF1", int(t[k]), 0, float(pn[k]), 0.0, -1.0, 0.3, 0.0, 0.0)
            for i in esc_instances:
                w.write("ESC", int(t[k]), i, 5000.0 + i)
            w.write("RCOU", int(t[k]), 1500, 1510, 1520, 1530)
    return path


def _one_line_error(path: Path, match: str) -> None:
    with pytest.raises(LogFormatError, match=match) as info:
        load_log(path)
    assert "\n" not in str(info.value)
    with pytest.raises(LogFormatError):
        list(iter_log_samples(path))


def test_good_log_reads_clean(tmp_path: Path) -> None:
    data = load_log(_log(tmp_path / "good.bin"))
    assert not data.warnings and data.skipped == 0 and not data.truncated
    assert len(data.streams["attitude"]) == N and len(data.streams["ekf"]) == N
    assert [f"esc{i}" for i in (1, 2, 3, 4)] == sorted(
        k for k in data.streams if k.startswith("esc")
    )


def test_missing_file(tmp_path: Path) -> None:
    _one_line_error(tmp_path / "nope.bin", "cannot read")


def test_empty_file(tmp_path: Path) -> None:
    (tmp_path / "empty.bin").write_bytes(b"")
    _one_line_error(tmp_path / "empty.bin", "empty file")


def test_random_bytes(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    (tmp_path / "random.bin").write_bytes(rng.integers(0, 256, 300_000, dtype=np.uint8).tobytes())
    _one_line_error(tmp_path / "random.bin", "not a DataFlash log")
    (tmp_path / "random.tlog").write_bytes(rng.integers(0, 256, 5_000, dtype=np.uint8).tobytes())
    _one_line_error(tmp_path / "random.tlog", "neither")


def test_random_bytes_with_fmt_signature(tmp_path: Path) -> None:
    """Random bytes that happen to hold the FMT signature still give a clean error."""
    rng = np.random.default_rng(3)
    junk = bytearray(rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes())
    junk[100:103] = b"\xa3\x95\x80"
    (tmp_path / "junk.bin").write_bytes(bytes(junk))
    _one_line_error(tmp_path / "junk.bin", "not a DataFlash log")


def test_text_file_named_bin(tmp_path: Path) -> None:
    (tmp_path / "notes.bin").write_text("FMT, 128, 89, FMT, BBnNZ, Type,Length\n" * 50)
    _one_line_error(tmp_path / "notes.bin", "not a DataFlash log")


def test_truncated_log_yields_what_it_holds(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    path = _log(tmp_path / "full.bin")
    raw = path.read_bytes()
    cut = tmp_path / "cut.bin"
    cut.write_bytes(raw[: len(raw) * 2 // 3 + 5])
    with caplog.at_level(logging.WARNING):
        data = load_log(cut)
    assert data.truncated and any("truncated" in w for w in data.warnings)
    assert any("truncated" in r.message for r in caplog.records)
    n = len(data.streams["attitude"])
    assert 10 < n < N
    np.testing.assert_allclose(
        data.streams["attitude"].values["roll"], np.radians(np.linspace(-5, 5, N)[:n]), atol=1e-4
    )


def test_corrupt_bytes_resync(tmp_path: Path) -> None:
    path = _log(tmp_path / "full.bin")
    raw = bytearray(path.read_bytes())
    mid = len(raw) // 2
    raw[mid : mid + 300] = bytes(300)  # a block of zeros, as DataFlash-over-MAVLink can leave
    (tmp_path / "corrupt.bin").write_bytes(bytes(raw))
    data = load_log(tmp_path / "corrupt.bin")
    assert data.skipped >= 1 and any("corrupt" in w for w in data.warnings)
    n = len(data.streams["attitude"])
    assert N - 10 < n < N  # the records around the hole are lost, the rest is read
    assert np.all(np.diff(data.streams["attitude"].t_s) > 0)


def test_no_ekf_messages_warns(tmp_path: Path) -> None:
    data = load_log(_log(tmp_path / "noekf.bin", ekf=False))
    assert "ekf" not in data.streams
    assert any("no EKF" in w for w in data.warnings)


def test_missing_esc_instance_warns(tmp_path: Path) -> None:
    data = load_log(_log(tmp_path / "esc.bin", esc_instances=(0, 1, 3)))
    assert "esc3" not in data.streams and "esc4" in data.streams
    assert any("no instance [2]" in w for w in data.warnings)


def test_nan_fields_dropped_and_counted(tmp_path: Path) -> None:
    data = load_log(_log(tmp_path / "nan.bin", nan_at=20))
    assert len(data.streams["ekf"]) == N - 1 and len(data.streams["attitude"]) == N
    assert data.skipped == 1 and any("NaN" in w for w in data.warnings)
    assert np.all(np.isfinite(data.streams["ekf"].values["pn"]))


def test_time_going_backwards_dropped_and_counted(tmp_path: Path) -> None:
    data = load_log(_log(tmp_path / "back.bin", back_at=30))
    for name in ("attitude", "ekf", "motors", "esc1"):
        s = data.streams[name]
        assert len(s) == N - 1, name
        assert np.all(np.diff(s.t_s) > 0), name
    assert data.skipped == 4 + 3  # attitude, ekf, motors, 4 esc streams
    assert any("back in time" in w for w in data.warnings)


def test_garbage_tail_is_tolerated(tmp_path: Path) -> None:
    """Block logs end in padding: no error, no 'corrupt' warning for a short tail."""
    path = _log(tmp_path / "full.bin")
    (tmp_path / "pad.bin").write_bytes(path.read_bytes() + b"\xff" * 200)
    data = load_log(tmp_path / "pad.bin")
    assert len(data.streams["attitude"]) == N and not data.warnings


@pytest.mark.skipif(
    not (ROOT / "monitor" / "inspect.py").exists(), reason="monitor/inspect.py absent"
)
def test_inspect_cli_exit_code_2_on_bad_input(tmp_path: Path) -> None:
    (tmp_path / "empty.bin").write_bytes(b"")
    (tmp_path / "notes.bin").write_text("not a log\n")
    exe = Path(sys.executable).with_name("fdi-monitor")
    for path in (tmp_path / "empty.bin", tmp_path / "notes.bin"):
        cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "monitor"]
        proc = subprocess.run(
            [*cmd, "inspect", str(path)],
            capture_output=True,
            text=True,
            timeout=60,
            env={**os.environ, "PYTHONWARNINGS": "ignore"},
        )
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def _tlog(path: Path, n: int = 40) -> bytes:
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out = bytearray()
    for k in range(n):
        t_ms = 1_000 + 100 * k
        for m in (
            mavlink.MAVLink_attitude_message(t_ms, 0.01 * k, 0.0, 0.5, 0.0, 0.0, 0.0),
            mavlink.MAVLink_local_position_ned_message(t_ms, 0.1 * k, 0.0, -2.0, 1.0, 0.0, 0.0),
        ):
            out += struct.pack(">Q", 1_700_000_000_000_000 + t_ms * 1000) + m.pack(mav)
    path.write_bytes(bytes(out))
    return bytes(out)


def test_tlog_with_corrupt_bytes_counts_them(tmp_path: Path) -> None:
    raw = bytearray(_tlog(tmp_path / "ok.tlog"))
    mid = len(raw) // 2
    raw[mid : mid + 40] = bytes(range(40))
    (tmp_path / "bad.tlog").write_bytes(bytes(raw))
    data = load_log(tmp_path / "bad.tlog")
    assert 30 < len(data.streams["ekf"]) < 40
    assert data.skipped >= 1 and any("corrupt" in w for w in data.warnings)
    assert np.all(np.diff(data.streams["ekf"].t_s) > 0)


def test_truncated_tlog_keeps_complete_messages(tmp_path: Path) -> None:
    raw = _tlog(tmp_path / "ok.tlog")
    (tmp_path / "cut.tlog").write_bytes(raw[: len(raw) - 7])
    data = load_log(tmp_path / "cut.tlog")
    assert len(data.streams["attitude"]) == 40 and len(data.streams["ekf"]) == 39


def test_message_lacking_table_fields_is_skipped_with_warning(tmp_path: Path) -> None:
    path = tmp_path / "odd.bin"
    with DataFlashWriter(path, start_time_us=0) as w:
        w.add_format(100, "ATT", "QccC", "TimeUS,Roll,Pitch,Yaw")
        w.add_format(101, "ESC", "Qf", "TimeUS,RPM")  # no Instance
        w.add_format(102, "XKF1", "Qfff", "TimeUS,PN,PE,PD")  # no velocities
        for k in range(10):
            w.write("ATT", 1000 * k, 1.0, 2.0, 3.0)
            w.write("ESC", 1000 * k, 100.0)
            w.write("XKF1", 1000 * k, 1.0, 2.0, 3.0)
    data = load_log(path)
    assert len(data.streams["attitude"]) == 10
    assert not any(k.startswith("esc") for k in data.streams) and "ekf" not in data.streams
    assert any("ESC has no numeric Instance" in w for w in data.warnings)
    assert any("XKF1 has no numeric VN, VE, VD" in w for w in data.warnings)


def test_fuzzed_real_log_never_crashes(real_logs_dir: Path) -> None:
    """Random byte flips, random blocks, cuts and spoilt FMTs: a result or LogFormatError only."""
    rng = np.random.default_rng(2024)
    base = (real_logs_dir / "quad_rrc_real_goodprop_hover_1.bin").read_bytes()[:200_000]
    outcomes = {"ok": 0, "error": 0}
    for i in range(40):
        raw = bytearray(base)
        at = int(rng.integers(0, len(raw) - 100))
        if i % 4 == 0:
            for p in rng.integers(0, len(raw), 40).tolist():
                raw[p] = int(rng.integers(0, 256))
        elif i % 4 == 1:
            raw[at : at + 100] = rng.integers(0, 256, 100, dtype=np.uint8).tobytes()
        elif i % 4 == 2:
            raw = raw[:at]
        else:
            p = raw.find(b"\xa3\x95\x80", int(rng.integers(0, 20_000)))
            raw[p + 3 : p + 60] = rng.integers(0, 256, 57, dtype=np.uint8).tobytes()
        try:
            data = load_log_bytes(bytes(raw))
            outcomes["ok"] += 1
            assert all(np.all(np.diff(s.t_s) >= 0) for s in data.streams.values())
        except LogFormatError as exc:
            assert "\n" not in str(exc)
            outcomes["error"] += 1
    assert outcomes["ok"] >= 30


def load_log_bytes(raw: bytes) -> LogData:
    return decode_log(DataFlashLog(raw))
