"""Live on 127.0.0.1: ``fdi-sitl fly --fault 3:dead@20`` (a simulated ArduCopter hexa-X whose motor
3 dies at 20 s) against ``fdi-monitor`` over UDP. The vehicle's own DataFlash log records what the
companion sent (MSG ``SRC=1/191:...`` and NVF records, as ArduPilot does): the daemon names motor 3
failed within 0.5 s of the loss, names no other motor, and reports FDI_FAIL = 3.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from daemon_helpers import BIN, ROOT, free_udp_port, start_monitor, stop_process, wait_ready

from monitor.logs.dataflash import DataFlashLog

MODEL = ROOT / "models" / "hexa-x-rpm.onnx"
MOTOR, ONSET_S, DURATION_S, SPEED = 3, 20.0, 23.0, 4.0
DELAY_TARGET_S = 0.5


def _fly(tmp_path: Path, env: dict[str, str] | None = None) -> tuple[DataFlashLog, str]:
    """The dead-motor flight against the daemon; the vehicle's log and the daemon's stderr."""
    if not (BIN / "fdi-sitl").exists():
        pytest.skip("fdi-sitl is not installed in .venv")
    port = free_udp_port()
    mon = start_monitor(["--connect", f"udpin:127.0.0.1:{port}", "--model", str(MODEL)], env=env)
    wait_ready(mon)
    log = tmp_path / "vehicle.bin"
    cmd = [
        str(BIN / "fdi-sitl"),
        "fly",
        "--connect",
        f"udpout:127.0.0.1:{port}",
        "--fault",
        f"{MOTOR}:dead@{ONSET_S:g}",
        "--speed",
        str(SPEED),
        "--duration",
        str(DURATION_S),
        "--log",
        str(log),
    ]
    fly = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    rc, _, err, _ = stop_process(mon)
    assert fly.returncode == 0, fly.stderr[-2000:]
    assert rc == 0, err[-2000:]
    return DataFlashLog(log), err


def _ours(df: DataFlashLog) -> list[tuple[float, str]]:
    return [(t, text.split(":", 1)[1]) for t, text in df.messages if text.startswith("SRC=1/191:")]


def test_live_dead_motor_named_within_half_a_second(tmp_path: Path) -> None:
    df, err = _fly(tmp_path)
    ours = _ours(df)
    failed = [(t, int(m.group(1)), s) for t, s in ours if (m := re.search(r"motor (\d) failed", s))]
    assert failed, f"no motor named failed; ours: {ours}; stderr {err[-2000:]}"
    assert {m for _, m, _ in failed} == {MOTOR}, failed
    t, _, text = failed[0]
    assert 0.0 < t - ONSET_S <= DELAY_TARGET_S, failed
    assert text == f"FDI: motor {MOTOR} failed (dead)"
    nvf = df.columns("NVF")
    rows = zip(df.time_s("NVF"), nvf["Name"], nvf["Value"], strict=True)
    fail = [(tt, v) for tt, n, v in rows if str(n) == "FDI_FAIL"]
    assert fail and all(v == 0.0 for tt, v in fail if tt < ONSET_S)
    assert fail[-1][1] == float(MOTOR)


def test_failure_rules_switched_off_by_the_config(tmp_path: Path) -> None:
    """``failure.enabled: false`` (here ``FDI_FAILURE_ENABLED``) reaches the daemon's detector:
    the same flight names no motor failed."""
    df, _ = _fly(tmp_path, env={"FDI_FAILURE_ENABLED": "false"})
    assert not [s for _, s in _ours(df) if "failed" in s]
