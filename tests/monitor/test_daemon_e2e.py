"""End to end on 127.0.0.1: ``fdi-sitl fly`` (a simulated ArduCopter, hexa-X) with a mid-flight
tip loss, and ``fdi-monitor`` against it, directly over UDP and through MAVProxy routing between
them as on a companion computer. The checks read the vehicle's own DataFlash log, where (like
ArduPilot) it records what the companion sent: NVF records and MSG records of our STATUSTEXTs.

The model is the shipped ``models/hexa-x-rpm.onnx`` when it exists; before it ships, the tiny test
model (``training.fixtures.make_test_model``, reads the damaged rotor's RPM excess) stands in, so
the plumbing is tested at every commit.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest
from daemon_helpers import (
    BIN,
    ROOT,
    free_udp_port,
    start_monitor,
    stop_process,
    wait_ready,
    wait_udp_bound,
)

from monitor.logs.dataflash import DataFlashLog
from training.fixtures import make_test_model

SHIPPED = ROOT / "models" / "hexa-x-rpm.onnx"
FAULT_ROTOR, FAULT_SEVERITY, ONSET_S = 4, 0.15, 20.0
DURATION_S, SPEED = 32.0, 5.0
DETECTION_DELAY_TARGET_S = 5.0  # issue 4's median target for severities of 5 % or more
STATUSTEXT_SLACK_S = 1.5  # the STATUSTEXT rate limit and the 1 s decision dwell on top
NVF_NAMES = {f"FDI_R{i}" for i in range(1, 7)} | {"FDI_MAX", "FDI_ROTOR", "FDI_FAIL", "FDI_FAILN"}


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    if SHIPPED.exists():
        return SHIPPED
    # biased so the reference airframe's own rotor spread (about 5 % on rotor 1) reads healthy
    return make_test_model(tmp_path_factory.mktemp("model") / "hexa-x-rpm.onnx", bias=-0.03)


def _fly(connect: str, log: Path) -> subprocess.CompletedProcess[str]:
    if not (BIN / "fdi-sitl").exists():
        pytest.skip("fdi-sitl is not installed in .venv")
    cmd = [
        str(BIN / "fdi-sitl"),
        "fly",
        "--connect",
        connect,
        "--fault",
        f"{FAULT_ROTOR}:{FAULT_SEVERITY}@{ONSET_S:g}",
        "--speed",
        str(SPEED),
        "--duration",
        str(DURATION_S),
        "--log",
        str(log),
        # the shipped models were trained without the realism effects and read a realistic
        # healthy vehicle as damaged (docs/realism.md): this test checks the pipeline end to end
        "--realism-off",
        "all",
    ]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)


def _check_vehicle_log(log: Path) -> float:
    df = DataFlashLog(log)
    nvf = df.columns("NVF")
    names = {str(n) for n in nvf["Name"]}
    assert names == NVF_NAMES
    t_nvf = df.time_s("NVF")
    assert t_nvf[-1] > ONSET_S  # kept coming through the flight
    ours = [(t, text.split(":", 1)[1]) for t, text in df.messages if text.startswith("SRC=1/191:")]
    named = [(t, int(m.group(1)), s) for t, s in ours if (m := re.search(r"rotor (\d)", s))]
    assert named, f"no STATUSTEXT naming a rotor in the vehicle log; ours: {ours}"
    assert {r for _, r, _ in named} == {FAULT_ROTOR}, named
    t_alert = named[0][0]
    delay = t_alert - ONSET_S
    assert 0.0 < delay <= DETECTION_DELAY_TARGET_S + STATUSTEXT_SLACK_S, named
    assert re.fullmatch(
        rf"FDI: rotor {FAULT_ROTOR} damage \d+% \((warning|critical)\)", named[0][2]
    )
    return delay


def test_e2e_fly_and_monitor_over_udp(model: Path, tmp_path: Path) -> None:
    port = free_udp_port()
    mon = start_monitor(["--connect", f"udpin:127.0.0.1:{port}", "--model", str(model)])
    wait_ready(mon)
    log = tmp_path / "vehicle.bin"
    fly = _fly(f"udpout:127.0.0.1:{port}", log)
    rc, _, err, exit_s = stop_process(mon)
    assert fly.returncode == 0, fly.stderr[-2000:]
    assert rc == 0, err[-2000:]
    assert exit_s < 2.0
    assert (
        "vehicle frame hexa-x (from FRAME_CLASS / FRAME_TYPE)" in err
    )  # asked with PARAM_REQUEST_READ
    _check_vehicle_log(log)


def test_e2e_through_mavproxy(model: Path, tmp_path: Path) -> None:
    mavproxy = BIN / "mavproxy.py"
    if not mavproxy.exists():
        pytest.skip("MAVProxy (PyPI mavproxy) is not installed in .venv")
    vehicle_port, monitor_port = free_udp_port(), free_udp_port()
    state = tmp_path / "mavproxy"
    state.mkdir()
    router = subprocess.Popen(
        [
            str(mavproxy),
            f"--master=udpin:127.0.0.1:{vehicle_port}",
            f"--out=udpout:127.0.0.1:{monitor_port}",
            "--daemon",
            "--non-interactive",
            "--nowait",
            "--default-modules=",
            f"--state-basedir={state}",
            f"--logfile={state / 'mav.tlog'}",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        cwd=tmp_path,
    )
    mon = start_monitor(["--connect", f"udpin:127.0.0.1:{monitor_port}", "--model", str(model)])
    try:
        wait_udp_bound(vehicle_port)  # MAVProxy listens for the vehicle
        wait_ready(mon)  # the monitor listens for MAVProxy
        log = tmp_path / "vehicle.bin"
        fly = _fly(f"udpout:127.0.0.1:{vehicle_port}", log)
    finally:
        rc, _, err, _ = stop_process(mon)
        router.terminate()
        try:
            router.wait(10)
        except subprocess.TimeoutExpired:
            router.kill()
            router.wait()
    assert fly.returncode == 0, fly.stderr[-2000:]
    assert rc == 0, err[-2000:]
    assert "vehicle: system 1 component 1" in err  # the autopilot, not MAVProxy's own heartbeat
    _check_vehicle_log(log)


@pytest.mark.skipif(not SHIPPED.exists(), reason="no shipped models")
def test_e2e_a_realistic_vehicle_is_handed_to_the_realistic_models(tmp_path: Path) -> None:
    """A live realistic hexa-X (every realism effect on): its body rates put the flight out of
    the shipped models' domain, and the daemon tells the pilot that the realistic models judge
    it from then on (a STATUSTEXT the vehicle logs as MSG)."""
    if not (BIN / "fdi-sitl").exists():
        pytest.skip("fdi-sitl is not installed in .venv")
    port = free_udp_port()
    mon = start_monitor(["--connect", f"udpin:127.0.0.1:{port}"])
    wait_ready(mon)
    log = tmp_path / "vehicle.bin"
    cmd = [str(BIN / "fdi-sitl"), "fly", "--connect", f"udpout:127.0.0.1:{port}", "--speed"]
    cmd += [str(SPEED), "--duration", str(DURATION_S), "--log", str(log)]
    fly = subprocess.run(cmd, capture_output=True, text=True, timeout=120, cwd=ROOT)
    rc, _, err, _ = stop_process(mon)
    assert fly.returncode == 0, fly.stderr[-2000:]
    assert rc == 0, err[-2000:]
    assert "a model for noisy vehicles" in err and "models/realistic/hexa-x-rpm.onnx" in err
    ours = [text for _, text in DataFlashLog(log).messages if text.startswith("SRC=1/191:")]
    assert "SRC=1/191:FDI: noisy vehicle, realistic models judge" in ours, ours
