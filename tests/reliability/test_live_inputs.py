"""Live inputs that are not to be trusted: a vehicle reboot (time_boot_ms starts again) and a
changed system id. Both through the daemon as a subprocess against a MAVLink vehicle on UDP."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path
from typing import Any

from daemon_helpers import FakeVehicle, free_udp_port, start_monitor, stop_process, wait_ready

from training.fixtures import make_test_model


def _model(tmp: Path) -> Path:
    return make_test_model(tmp / "hexa-x-rpm.onnx", rotor_channel="rpm")


def _monitor(
    tmp: Path, env: dict[str, str] | None = None
) -> tuple[int, Path, subprocess.Popen[str]]:
    """``fdi-monitor`` on a free UDP port, ready, writing its states to ``tmp/live.jsonl``."""
    port, out = free_udp_port(), tmp / "live.jsonl"
    args = ["--connect", f"udpin:127.0.0.1:{port}", "--model", str(_model(tmp))]
    p = start_monitor([*args, "--output", str(out)], env=env)
    wait_ready(p)
    return port, out, p


def _fly(tmp: Path, **vehicle: Any) -> tuple[list[dict[str, Any]], str]:
    """One FakeVehicle at 8x against the monitor: the states it wrote and its stderr."""
    port, out, p = _monitor(tmp)
    v = FakeVehicle(port, speed=8.0, **vehicle).start()
    v.join(30.0)
    rc, _, err, _ = stop_process(p)
    v.stop()
    assert rc == 0, err
    return [json.loads(s) for s in out.read_text().splitlines()], err


def test_reboot_is_unknown_for_a_window(tmp_path: Path) -> None:
    lines, err = _fly(tmp_path, duration_s=50.0, reboot_at_s=25.0)
    assert "vehicle rebooted" in err
    before = [x for x in lines if 20.0 < x["t_s"] < 25.0]
    assert before and all(x["monitor_state"] != "UNKNOWN" for x in before)  # judged before
    reboot = [x for x in lines if "vehicle rebooted" in x["reason"]]
    assert reboot, "no state said the reboot"
    t0 = reboot[0]["t_s"]
    held = [x for x in lines if t0 <= x["t_s"] < t0 + 9.5]
    assert all(x["monitor_state"] == "UNKNOWN" for x in held)


def test_changed_system_id_is_not_followed(tmp_path: Path) -> None:
    """The vehicle (system 1) falls silent and an autopilot of system 2 streams: the monitor
    stays on system 1, UNKNOWN with the reason naming system 2."""
    port, out, p = _monitor(tmp_path)
    first = FakeVehicle(port, speed=8.0, duration_s=24.0, system_id=1).start()
    first.join(30.0)
    first.stop()
    second = FakeVehicle(port, speed=1.0, duration_s=5.0, system_id=2).start()
    second.join(30.0)
    rc, _, err, _ = stop_process(p)
    second.stop()
    assert rc == 0, err
    assert "an autopilot of system 2 is on the link" in err
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    last = lines[-1]
    assert last["monitor_state"] == "UNKNOWN"
    assert "system 2" in last["reason"], last


def test_link_system_id_names_the_vehicle(tmp_path: Path) -> None:
    """With ``link.system_id`` 3, an autopilot of system 2 heard first is never followed: the
    monitor waits for system 3 and judges it."""
    port, out, p = _monitor(tmp_path, env={"FDI_LINK_SYSTEM_ID": "3"})
    foreign = FakeVehicle(port, speed=8.0, duration_s=200.0, system_id=2).start()
    ours = None
    try:
        for _ in range(200):  # until the monitor has heard the foreign autopilot (20 s at most)
            if foreign.sent > 50:
                break
            foreign.join(0.1)
        ours = FakeVehicle(port, speed=8.0, duration_s=24.0, system_id=3).start()
        ours.join(30.0)
    finally:
        rc, _, err, _ = stop_process(p)
        foreign.stop()
        if ours is not None:
            ours.stop()
    assert rc == 0, err
    assert "waiting for system 3 (link.system_id)" in err
    assert "vehicle: system 3" in err
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    judged = [x for x in lines if x["monitor_state"] != "UNKNOWN"]
    assert judged, "system 3 never judged"


def test_nan_in_a_mavlink_float_is_named(tmp_path: Path) -> None:
    """ATTITUDE's roll rate NaN from 20 s: UNKNOWN from then on with the reason naming the
    non-finite field (not read as a stale stream)."""
    lines, _ = _fly(tmp_path, duration_s=30.0, nan_rates_at_s=20.0)
    before = [x for x in lines if 15.0 < x["t_s"] < 19.5]
    assert before and all(x["monitor_state"] != "UNKNOWN" for x in before)
    after = [x for x in lines if x["t_s"] >= 20.5]
    assert after and all(x["monitor_state"] == "UNKNOWN" for x in after)
    assert all("not finite" in x["reason"] for x in after), after[-1]
    assert not any("stale" in x["reason"] for x in after), after[-1]
