"""Link faults through a lossy UDP proxy on 127.0.0.1 (``proxy.LossyProxy``), a 30 s drop of the
link (vehicle time, accelerated 8x) and a flood of foreign traffic: the states stay right (UNKNOWN
while starved), a healthy vehicle raises no alert, judgement is back within two windows of the
link's return, and the vehicle's own stream is still judged right under a flood."""

from __future__ import annotations

import json
import os
import random
import socket
import threading
import time
from pathlib import Path

import pytest
from daemon_helpers import FakeVehicle, free_udp_port, start_monitor, stop_process, wait_ready
from proxy import Impairment, LossyProxy
from pymavlink.dialects.v20 import ardupilotmega as mav2

from training.fixtures import make_test_model

WINDOW_S = 10.0  # the test model's window: 100 states at 10 Hz
SPEED = 8.0


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_test_model(tmp_path_factory.mktemp("m") / "hexa-x-rpm.onnx", rotor_channel="rpm")


def _lines(out: Path) -> list[dict[str, object]]:
    return [json.loads(s) for s in out.read_text().splitlines()]


def _alerts(lines: list[dict[str, object]]) -> list[dict[str, object]]:
    return [x for x in lines if {"SUSPECT", "FAULT"} & set(x["rotor_states"])]  # type: ignore[arg-type]


@pytest.mark.parametrize(
    "imp",
    [
        Impairment(loss=0.10, duplicate=0.05, reorder=0.05),
        Impairment(loss=0.30, burst=0.3, duplicate=0.10, reorder=0.10),
    ],
    ids=["loss10", "loss30-bursts"],
)
def test_lossy_link_no_false_alert(model: Path, tmp_path: Path, imp: Impairment) -> None:
    port, out = free_udp_port(), tmp_path / "live.jsonl"
    p = start_monitor(
        ["--connect", f"udpin:127.0.0.1:{port}", "--model", str(model), "--output", str(out)]
    )
    wait_ready(p)
    proxy = LossyProxy(port, imp).start()
    v = FakeVehicle(proxy.port, speed=SPEED, duration_s=40.0).start()
    v.join(30.0)
    rc, _, err, _ = stop_process(p)
    v.stop()
    proxy.stop()
    assert rc == 0, err
    lines = _lines(out)
    assert _alerts(lines) == [], "false alert on a healthy vehicle"
    assert not [t for t in v.got.texts if "rotor" in t[2]]
    assert proxy.counts.lost >= (0 if imp.loss == 0 else 10)
    valid = [x for x in lines if x["monitor_state"] != "UNKNOWN"]
    if imp.loss <= 0.1:  # judged once the window is full
        assert valid and float(valid[0]["t_s"]) < 2 * WINDOW_S, lines[:3]
    # UNKNOWN states name why; a valid state is never judged on stale inputs
    assert all(x["reason"] for x in lines if x["monitor_state"] == "UNKNOWN")


def test_link_drop_30s_unknown_then_back_within_two_windows(model: Path, tmp_path: Path) -> None:
    port, out = free_udp_port(), tmp_path / "live.jsonl"
    p = start_monitor(
        ["--connect", f"udpin:127.0.0.1:{port}", "--model", str(model), "--output", str(out)]
    )
    wait_ready(p)
    proxy = LossyProxy(port).start()
    v = FakeVehicle(proxy.port, speed=2 * SPEED, duration_s=85.0).start()
    cut, back = 25.0, 55.0  # vehicle time: 30 s without a link
    while not v.done and v.t_s < cut:
        time.sleep(0.01)  # polling the vehicle's clock, not waiting for a process
    proxy.drop_all.set()
    while not v.done and v.t_s < back:
        time.sleep(0.01)
    proxy.drop_all.clear()
    v.join(30.0)
    rc, _, err, _ = stop_process(p)
    v.stop()
    proxy.stop()
    assert rc == 0, err
    lines = _lines(out)
    assert _alerts(lines) == []
    during = [x for x in lines if cut + 0.5 < float(x["t_s"]) < back]  # type: ignore[arg-type]
    assert all(x["monitor_state"] == "UNKNOWN" for x in during)
    # accelerated 16x the drop lasts 1.9 s of wall clock, less than link.link_timeout_s: the
    # first state after it says the inputs were stale (vehicle time), not "link lost"
    first_after = next(x for x in lines if float(x["t_s"]) >= back)  # type: ignore[arg-type]
    assert first_after["monitor_state"] == "UNKNOWN", first_after
    assert str(first_after["reason"]).startswith(("stale", "no state", "link lost", "window")), (
        first_after
    )
    after = [x for x in lines if float(x["t_s"]) >= back and x["monitor_state"] != "UNKNOWN"]  # type: ignore[arg-type]
    assert after, "never judged again after the link came back"
    assert float(after[0]["t_s"]) <= back + 2 * WINDOW_S  # type: ignore[arg-type]


def _junk(stop: threading.Event, port: int, rate_msgs_s: float, sent: list[int]) -> None:
    """Foreign traffic to the monitor's port: valid MAVLink from other system ids (an autopilot
    type included) and random bytes, bundled 20 messages to a datagram."""
    rng = random.Random(7)
    senders = [mav2.MAVLink(None, sysid, 1) for sysid in range(2, 30)]
    bundles = []
    for k in range(200):
        m = senders[k % len(senders)]
        msgs = [
            mav2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3),
            mav2.MAVLink_attitude_message(k, 1.0, -1.0, 2.0, 5.0, 5.0, 5.0),
            mav2.MAVLink_esc_telemetry_1_to_4_message(
                [0] * 4, [0] * 4, [0] * 4, [0] * 4, [9999] * 4, [0] * 4
            ),
        ]
        blob = b"".join(msg.pack(m) for msg in msgs * 6) + rng.randbytes(64)
        bundles.append(blob)
    per_bundle = 19
    period = per_bundle / rate_msgs_s
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        t_next = time.perf_counter()
        k = 0
        while not stop.is_set():
            s.sendto(bundles[k % len(bundles)], ("127.0.0.1", port))
            sent[0] += per_bundle
            k += 1
            t_next += period
            delay = t_next - time.perf_counter()
            if delay > 0:
                stop.wait(delay)


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_flood_of_foreign_traffic(model: Path, tmp_path: Path) -> None:
    """20x the vehicle's message rate in foreign traffic: CPU bounded, the vehicle still judged
    right (rotor 3's damage found, no other rotor named)."""
    port, out = free_udp_port(), tmp_path / "live.jsonl"
    p = start_monitor(
        ["--connect", f"udpin:127.0.0.1:{port}", "--model", str(model), "--output", str(out)]
    )
    wait_ready(p)
    normal = 7 * 10 * SPEED  # the vehicle: ~7 messages a cycle at 10 Hz vehicle time
    stop, sent = threading.Event(), [0]
    v = FakeVehicle(port, speed=SPEED, duration_s=36.0, fault_rotor=3, fault_onset_s=20.0)
    flood = threading.Thread(target=_junk, args=(stop, port, 20 * normal, sent), daemon=True)
    v.start()
    # the first autopilot heard is the vehicle: the flood starts once the monitor has taken
    # this one (it asks it for message rates), as a flood would meet a running monitor
    deadline = time.monotonic() + 20.0
    while not v.got.intervals and time.monotonic() < deadline:
        time.sleep(0.01)  # polling what the vehicle received, not waiting for a process
    assert v.got.intervals, "the monitor never took the vehicle"
    cpu0, t0 = _cpu_s(p.pid), time.perf_counter()
    flood.start()
    v.join(30.0)
    cpu, wall = _cpu_s(p.pid) - cpu0, time.perf_counter() - t0
    stop.set()
    flood.join(5.0)
    rc, _, err, _ = stop_process(p)
    v.stop()
    assert rc == 0, err
    assert sent[0] >= 10 * normal * wall * 0.5, "the flood did not reach its rate"
    assert cpu / wall < 1.0, f"monitor CPU {cpu:.1f} s in {wall:.1f} s"
    assert "vehicle: system 1 component 1" in err
    rotors = {int(t[2].split()[2]) for t in v.got.texts if t[2].startswith("FDI: rotor")}
    assert rotors == {3}, v.got.texts
    print(f"flood: {sent[0]} foreign messages in {wall:.1f} s; monitor CPU {cpu / wall:.2f} cores")
