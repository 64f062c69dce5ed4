"""The live daemon as a subprocess against a MAVLink vehicle over real UDP on 127.0.0.1.

The vehicle here is ``daemon_helpers.FakeVehicle`` (a scripted hover, fast to run) and the model
the tiny test model, so these tests check the daemon's plumbing and decisions end to end; the same
checks against ``fdi-sitl fly`` and the shipped model are in ``test_daemon_e2e.py``.
"""

from __future__ import annotations

import json
import math
import re
from pathlib import Path
from typing import Any

import pytest
from daemon_helpers import FakeVehicle, free_udp_port, start_monitor, stop_process, wait_ready

from training.fixtures import make_test_model

NVF_NAMES = {f"FDI_R{i}" for i in range(1, 7)} | {"FDI_MAX", "FDI_ROTOR", "FDI_FAIL", "FDI_FAILN"}


@pytest.fixture(scope="module")
def rpm_model(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_test_model(tmp_path_factory.mktemp("model") / "hexa-x-rpm.onnx")


def _fly(
    port: int, join_s: float, args: list[str], env: dict[str, str] | None = None, **vehicle: Any
) -> tuple[FakeVehicle, tuple[int, str, str, float]]:
    """``fdi-monitor --connect udpin:127.0.0.1:PORT ARGS`` against a ``FakeVehicle(port,
    **vehicle)`` flown for up to ``join_s`` seconds, then stopped: the vehicle and
    ``stop_process``'s ``(rc, stdout, stderr, exit_s)``."""
    p = start_monitor(["--connect", f"udpin:127.0.0.1:{port}", *args], env=env)
    wait_ready(p)  # READY=1: listening on the port, models open
    v = FakeVehicle(port, **vehicle).start()
    v.join(join_s)
    stopped = stop_process(p)
    v.stop()
    return v, stopped


def test_live_fault_alert_names_the_right_rotor(rpm_model: Path, tmp_path: Path) -> None:
    port = free_udp_port()
    out = tmp_path / "live.jsonl"
    v, (rc, _, err, exit_s) = _fly(
        port,
        30.0,
        ["--model", str(rpm_model), "--output", str(out)],
        speed=8.0,
        duration_s=36.0,
        fault_rotor=4,
        fault_onset_s=20.0,
    )
    assert rc == 0, err
    assert exit_s < 2.0
    assert "assuming hexa-x from its HEARTBEAT type" in err  # this vehicle serves no parameters
    # STATUSTEXT naming rotor 4 within the detection-delay target, and no other rotor named
    named_rotors = [
        (t, int(m.group(1)), text)
        for t, _, text in v.got.texts
        if (m := re.search(r"rotor (\d)", text))
    ]
    assert named_rotors, f"no rotor STATUSTEXT; got {v.got.texts}; stderr {err[-2000:]}"
    assert {r for _, r, _ in named_rotors} == {4}
    t_alert = named_rotors[0][0]
    assert 20.0 < t_alert <= 20.0 + 10.0
    assert re.fullmatch(r"FDI: rotor 4 damage \d+% \((warning|critical)\)", named_rotors[0][2])
    # NAMED_VALUE_FLOATs at about 2 Hz of vehicle time, FDI_ROTOR 4 at the end
    names = {n for _, n, _ in v.got.named}
    assert names == NVF_NAMES
    r4 = [(t, val) for t, n, val in v.got.named if n == "FDI_R4"]
    span = r4[-1][0] - r4[0][0]
    assert 1.5 <= (len(r4) - 1) / span <= 2.5
    assert [val for _, n, val in v.got.named if n == "FDI_ROTOR"][-1] == 4.0
    assert r4[-1][1] > 5.0  # percent
    # the companion's heartbeat: onboard controller, component 191, the vehicle's system id
    assert v.got.heartbeats and all(hb[1:] == (1, 191, 18) for hb in v.got.heartbeats)
    # message rates asked with SET_MESSAGE_INTERVAL (10 Hz = 100000 us)
    asked = {mid for _, mid, us in v.got.intervals if us == 100000.0}
    assert {30, 32, 11030, 11031, 36, 1} <= asked
    # replay-format JSON lines, vehicle time, UNKNOWN before the window fills
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert set(lines[0]) >= {"t_s", "severity", "interval", "rotor_states", "monitor_state"}
    assert lines[0]["monitor_state"] == "UNKNOWN" and lines[0]["severity"] is None
    assert "HEALTHY" not in lines[0]["rotor_states"]
    assert lines[-1]["monitor_state"] in ("SUSPECT", "FAULT")
    assert lines[-1]["rotor_states"][3] in ("SUSPECT", "FAULT")


def test_link_loss_unknown_then_recovery_without_alert(rpm_model: Path, tmp_path: Path) -> None:
    port = free_udp_port()
    out = tmp_path / "loss.jsonl"
    v, (rc, _, err, _) = _fly(
        port,
        30.0,
        ["--model", str(rpm_model), "--output", str(out)],
        env={"FDI_LINK_LINK_TIMEOUT_S": "0.5"},
        speed=10.0,
        duration_s=45.0,
        blackout=(15.0, 25.0),
    )
    assert rc == 0, err
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    valid_before = [x for x in lines if x["t_s"] < 15.0 and x["monitor_state"] == "HEALTHY"]
    assert valid_before, "never healthy before the link loss"
    lost = [x for x in lines if x["reason"] == "link lost"]
    assert lost and all(x["monitor_state"] == "UNKNOWN" for x in lost)
    assert "link lost" in err
    # after the gap the window refills (UNKNOWN), then the monitor is healthy again
    after = [x for x in lines if x["t_s"] >= 25.0]
    assert after[0]["monitor_state"] == "UNKNOWN"
    healthy_again = [x["t_s"] for x in after if x["monitor_state"] == "HEALTHY"]
    assert healthy_again, [(x["t_s"], x["reason"]) for x in after[-5:]]
    assert healthy_again[0] >= 25.0 + 9.0  # only once the window has refilled
    assert all(s in ("HEALTHY", "UNKNOWN") for x in lines for s in x["rotor_states"])
    assert not [t for t in v.got.texts if "rotor" in t[2]]
    # rates were asked again after the link came back
    assert any(t >= 25.0 for t, _, _ in v.got.intervals)


def test_vehicle_reboot_asks_rates_again(rpm_model: Path, tmp_path: Path) -> None:
    port = free_udp_port()
    v, (rc, _, err, _) = _fly(
        port, 20.0, ["--model", str(rpm_model)], speed=10.0, duration_s=25.0, reboot_at_s=15.0
    )
    assert rc == 0, err
    assert "vehicle rebooted" in err
    first = {mid for t, mid, _ in v.got.intervals if t < 15.0}
    again = {mid for t, mid, _ in v.got.intervals if t >= 15.0}
    assert first == again == {30, 32, 11030, 11031, 36, 1}


def test_vehicle_outside_the_model_domain_reads_unknown(rpm_model: Path, tmp_path: Path) -> None:
    """An octocopter (no model for it): UNKNOWN all the way, NaN severities, no rotor named."""
    from pymavlink.dialects.v20 import ardupilotmega as mav2

    port = free_udp_port()
    out = tmp_path / "octo.jsonl"
    v, (rc, _, err, _) = _fly(
        port,
        20.0,
        ["--output", str(out)],
        speed=10.0,
        duration_s=16.0,
        mav_type=mav2.MAV_TYPE_OCTOROTOR,
    )
    assert rc == 0, err
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    assert lines and all(x["monitor_state"] == "UNKNOWN" for x in lines)
    assert all(s == "UNKNOWN" for x in lines for s in x["rotor_states"])
    assert str(lines[-1]["reason"]).startswith("out of domain")
    r1 = [val for _, n, val in v.got.named if n == "FDI_R1"]
    assert r1 and all(math.isnan(x) for x in r1)
    assert not [t for t in v.got.texts if "rotor" in t[2]]


def test_signed_output_with_a_key_file(rpm_model: Path, tmp_path: Path) -> None:
    key = tmp_path / "signing.key"
    key.write_text(bytes(range(32)).hex())
    port = free_udp_port()
    v, (rc, _, err, _) = _fly(
        port,
        15.0,
        ["--model", str(rpm_model)],
        env={"FDI_LINK_SIGNING_KEY_FILE": str(key)},
        speed=8.0,
        duration_s=16.0,
        signing_key=bytes(range(32)),  # the vehicle signs too: unsigned input is rejected
    )
    assert rc == 0, err
    assert v.frames_v2 > 10
    assert v.frames_signed == v.frames_v2  # every frame the companion sent is signed


@pytest.mark.parametrize(("esc", "channel"), [(True, "rpm"), (False, "pwm")])
def test_model_choice_follows_the_stream(esc: bool, channel: str, tmp_path: Path) -> None:
    """Without --model: the model in models_dir for the vehicle's frame and rotor channel kind
    (ESC RPM when the vehicle reports it, else motor outputs)."""
    models = tmp_path / "models"
    models.mkdir()
    make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm", name="stand-in-rpm")
    make_test_model(models / "hexa-x-pwm.onnx", rotor_channel="pwm", name="stand-in-pwm")
    port = free_udp_port()
    v, (rc, out, err, _) = _fly(
        port,
        15.0,
        [],
        env={"FDI_MODEL_MODELS_DIR": str(models)},
        speed=8.0,
        duration_s=14.0,
        esc_telemetry=esc,
    )
    assert rc == 0, err
    assert f"model stand-in-{channel} test (hexa-x, {channel})" in err
    assert f"model: stand-in-{channel}" in out  # the summary at exit
    assert ("no ESC RPM: using motor outputs" in err) == (not esc)


def test_stale_stream_reads_unknown(rpm_model: Path, tmp_path: Path) -> None:
    """ESC telemetry stops for 6 s while everything else flows: UNKNOWN (stale), then back."""
    port = free_udp_port()
    out = tmp_path / "stale.jsonl"
    v, (rc, _, err, _) = _fly(
        port,
        20.0,
        ["--model", str(rpm_model), "--output", str(out)],
        speed=10.0,
        duration_s=34.0,
        esc_blackout=(15.0, 21.0),
    )
    assert rc == 0, err
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    dark = [x for x in lines if 16.5 <= x["t_s"] < 21.0]
    assert dark and all(x["monitor_state"] == "UNKNOWN" for x in dark)
    assert any("esc" in str(x["reason"]) for x in dark), {x["reason"] for x in dark}
    assert lines[-1]["monitor_state"] == "HEALTHY"  # the window refilled after the gap
    assert not [t for t in v.got.texts if "rotor" in t[2]]


def test_live_cw_x_vehicle_alert_names_its_own_motor(rpm_model: Path, tmp_path: Path) -> None:
    """A HEXA CW_X vehicle (FRAME_TYPE 14 from its parameters) with a hexa-X model: served through
    the permutation by position; the STATUSTEXT names the vehicle's own motor 3 (the hexa-X
    model's rotor 4 position)."""
    port = free_udp_port()
    v, (rc, _, err, _) = _fly(
        port,
        30.0,
        ["--model", str(rpm_model)],
        speed=8.0,
        duration_s=32.0,
        fault_rotor=3,
        fault_onset_s=16.0,
        params={"FRAME_CLASS": 2.0, "FRAME_TYPE": 14.0},
    )
    assert rc == 0, err
    assert "vehicle frame hexa-cw-x (from FRAME_CLASS / FRAME_TYPE)" in err
    assert "read vehicle motors 2,5,6,3,1,4" in err
    named = [
        (int(m.group(1)), text)
        for _, _, text in v.got.texts
        if (m := re.search(r"rotor (\d)", text))
    ]
    assert named, f"no rotor STATUSTEXT; got {v.got.texts}; stderr {err[-2000:]}"
    assert {r for r, _ in named} == {3}
    assert re.fullmatch(r"FDI: rotor 3 damage \d+% \((warning|critical)\)", named[0][1])
    assert [val for _, n, val in v.got.named if n == "FDI_ROTOR"][-1] == 3.0


def test_live_motor_output_vehicle_learns_its_baseline(tmp_path: Path) -> None:
    """A vehicle without ESC telemetry over UDP: the daemon learns the flight's in-flight baseline
    (on by default for motor outputs), then judges with the model for after it, and names the
    damaged rotor."""
    models = tmp_path / "models"
    models.mkdir()
    make_test_model(models / "hexa-x-pwm.onnx", rotor_channel="pwm", name="stand-in-pwm")
    make_test_model(
        models / "hexa-x-pwm-inflight.onnx",
        rotor_channel="pwm",
        name="stand-in-after",
        after_in_flight_baseline=True,
    )
    port = free_udp_port()
    v, (rc, _, err, _) = _fly(
        port,
        30.0,
        [],
        env={"FDI_MODEL_MODELS_DIR": str(models)},
        speed=8.0,
        duration_s=36.0,
        esc_telemetry=False,
        fault_rotor=4,
        fault_onset_s=20.0,
    )
    assert rc == 0, err
    assert "model stand-in-pwm test (hexa-x, pwm)" in err
    assert "after the in-flight baseline is learnt: model stand-in-after" in err
    m = re.search(r"in-flight baseline learnt at t = ([\d.]+) s", err)
    assert m is not None and float(m.group(1)) < 20.0, err[-2000:]
    named = {int(g.group(1)) for _, _, text in v.got.texts if (g := re.search(r"rotor (\d)", text))}
    assert named == {4}, err[-2000:]
    assert any(text == "FDI: in-flight baseline learnt" for _, _, text in v.got.texts)
