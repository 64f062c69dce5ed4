"""Security: metrics on loopback by default, MAVLink 2 signing enforced, the fixed set of messages
the daemon may send (never a command that changes how the vehicle flies), no shell, and the
systemd unit's ``systemd-analyze security`` exposure at 3.0 or lower."""

from __future__ import annotations

import ast
import re
import shutil
import socket
import subprocess
import time
from pathlib import Path

import pytest
from daemon_helpers import (
    ROOT,
    FakeVehicle,
    free_tcp_port,
    free_udp_port,
    start_monitor,
    stop_process,
    wait_ready,
)
from pymavlink.dialects.v20 import ardupilotmega as mav2

from monitor.daemon import egress
from monitor.daemon.config import MetricsConfig, load_config
from monitor.daemon.link import SIGNING_EPOCH_S, MavCodec
from training.fixtures import make_test_model

KEY = bytes(range(32))
UNIT = ROOT / "deploy" / "fdi-monitor.service"
MAX_EXPOSURE = 3.0


# -- metrics -------------------------------------------------------------------------------
def test_metrics_default_to_loopback() -> None:
    assert load_config(None, environ={}, cli={}).metrics.address is None  # off by default
    assert MetricsConfig(listen="9108").address == ("127.0.0.1", 9108)
    assert MetricsConfig(listen=":9108").address == ("127.0.0.1", 9108)


def _listening(port: int) -> list[str]:
    """Local addresses (hex, as /proc/net/tcp{,6} write them) listening on ``port``."""
    found = []
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            addr, _, port_hex = local.rpartition(":")
            if int(port_hex, 16) == port and state == "0A":  # LISTEN
                found.append(addr)
    return found


def test_metrics_port_alone_binds_loopback_only(tmp_path: Path) -> None:
    port = free_tcp_port()
    p = start_monitor(
        ["--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--metrics", str(port)],
        env={"FDI_MODEL_MODELS_DIR": str(_models(tmp_path))},
    )
    try:
        wait_ready(p)
        addrs = _listening(port)
    finally:
        rc, _, err, _ = stop_process(p)
    assert rc == 0, err
    assert addrs == ["0100007F"], addrs  # 127.0.0.1, nothing on 0.0.0.0 or ::


def _models(tmp: Path) -> Path:
    d = tmp / "models"
    d.mkdir(exist_ok=True)
    make_test_model(d / "hexa-x-rpm.onnx", rotor_channel="rpm")
    return d


# -- signing -------------------------------------------------------------------------------
def _sender(key: bytes | None, system: int = 1) -> mav2.MAVLink:
    m = mav2.MAVLink(None, system, 1)
    if key is not None:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.link_id = 0
        m.signing.timestamp = int((time.time() - SIGNING_EPOCH_S) * 100_000)
    return m


def _hb() -> mav2.MAVLink_message:
    return mav2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3)


def test_signing_accepts_only_valid_signatures() -> None:
    codec = MavCodec(1, 191, KEY)
    good = _sender(KEY)
    assert [m.get_type() for m in codec.feed(_hb().pack(good))] == ["HEARTBEAT"]
    errors = codec.parse_errors
    assert codec.feed(_hb().pack(_sender(None))) == []  # unsigned
    assert codec.feed(_hb().pack(_sender(bytes(32)))) == []  # signed with another key
    replayed = _hb().pack(good)
    assert codec.feed(replayed) and codec.feed(replayed) == []  # the same frame twice
    tampered = bytearray(_hb().pack(good))
    tampered[12] ^= 0x01  # payload changed, CRC fixed up: only the signature can tell
    assert codec.feed(_recrc(tampered)) == []
    assert codec.parse_errors == errors + 4
    # a forged frame with a far-future timestamp does not lock the real stream out
    forger = _sender(bytes(32))
    forger.signing.timestamp += 10**12
    assert codec.feed(_hb().pack(forger)) == []
    assert [m.get_type() for m in codec.feed(_hb().pack(good))] == ["HEARTBEAT"]


def _recrc(buf: bytearray) -> bytes:
    """A MAVLink 2 signed frame with its CRC recomputed over the changed payload."""
    from pymavlink.generator.mavcrc import x25crc

    n = buf[1]
    msg_id = buf[7] | buf[8] << 8 | buf[9] << 16
    crc = x25crc(bytes(buf[1 : 10 + n]))
    crc.accumulate(bytes([mav2.mavlink_map[msg_id].crc_extra]))
    buf[10 + n] = crc.crc & 0xFF
    buf[11 + n] = crc.crc >> 8
    return bytes(buf)


def test_codec_without_a_key_accepts_unsigned() -> None:
    assert [m.get_type() for m in MavCodec().feed(_hb().pack(_sender(None)))] == ["HEARTBEAT"]


# -- what the daemon may send ----------------------------------------------------------------
FLIGHT_COMMANDS = (
    mav2.MAV_CMD_COMPONENT_ARM_DISARM,
    mav2.MAV_CMD_DO_SET_MODE,
    mav2.MAV_CMD_NAV_LAND,
    mav2.MAV_CMD_NAV_RETURN_TO_LAUNCH,
    mav2.MAV_CMD_DO_MOTOR_TEST,
    mav2.MAV_CMD_DO_FLIGHTTERMINATION,
    mav2.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
)


def test_egress_refuses_anything_that_commands_the_vehicle() -> None:
    for cmd in FLIGHT_COMMANDS:
        msg = mav2.MAVLink_command_long_message(1, 1, cmd, 0, 1, 0, 0, 0, 0, 0, 0)
        assert not egress.allowed(msg), cmd
    for msg in (
        mav2.MAVLink_param_set_message(1, 1, b"MOT_SPIN_MIN", 0.0, 9),
        mav2.MAVLink_set_mode_message(1, 1, 4),
        mav2.MAVLink_rc_channels_override_message(1, 1, *([1500] * 8)),
        mav2.MAVLink_manual_control_message(1, 0, 0, 500, 0, 0),
        mav2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3),  # posing as an autopilot
    ):
        assert not egress.allowed(msg), msg.get_type()


def test_only_allowed_messages_are_built_in_monitor() -> None:
    """Every MAVLink message class the monitor's code constructs is one egress allows."""
    built = set()
    for path in (ROOT / "monitor").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Attribute) and re.fullmatch(r"MAVLink_\w+_message", node.attr):
                built.add(node.attr)
    ids = {getattr(mav2, name).id for name in built}
    assert ids and ids <= egress.ALLOWED_MESSAGES, built


def test_live_daemon_sends_only_the_allowed_set(tmp_path: Path) -> None:
    """A flight with a damaged rotor, frame parameters served and a reboot (rates asked again):
    every message the vehicle received from the monitor, by id and command."""
    port = free_udp_port()
    p = start_monitor(
        [
            "--connect",
            f"udpin:127.0.0.1:{port}",
            "--model",
            str(_models(tmp_path) / "hexa-x-rpm.onnx"),
        ]
    )
    wait_ready(p)
    v = FakeVehicle(
        port,
        speed=8.0,
        duration_s=34.0,
        fault_rotor=2,
        fault_onset_s=18.0,
        reboot_at_s=30.0,
        params={"FRAME_CLASS": 2.0, "FRAME_TYPE": 1.0},
    ).start()
    v.join(30.0)
    rc, _, err, _ = stop_process(p)
    v.stop()
    assert rc == 0, err
    got = v.got.ids
    allowed = {
        (mav2.MAVLINK_MSG_ID_HEARTBEAT, -1),
        (mav2.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT, -1),
        (mav2.MAVLINK_MSG_ID_STATUSTEXT, -1),
        (mav2.MAVLINK_MSG_ID_PARAM_REQUEST_READ, -1),
        (mav2.MAVLINK_MSG_ID_COMMAND_LONG, mav2.MAV_CMD_SET_MESSAGE_INTERVAL),
        (mav2.MAVLINK_MSG_ID_COMMAND_LONG, mav2.MAV_CMD_REQUEST_MESSAGE),
    }
    assert got <= allowed, got - allowed
    # the flight exercised every kind the monitor sends
    assert {i for i, _ in got} >= {0, 251, 253, 20, 76}, got
    assert "refused to send" not in err


# -- no shell ----------------------------------------------------------------------------------
def test_no_shell_execution_in_monitor() -> None:
    """No subprocess, os.system, eval or exec anywhere in the onboard package."""
    banned = {"system", "popen", "eval", "exec", "execv", "execvp", "spawnv"}
    for path in (ROOT / "monitor").rglob("*.py"):
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import | ast.ImportFrom):
                names = [a.name for a in node.names] + [getattr(node, "module", "") or ""]
                assert "subprocess" not in names, path
            if isinstance(node, ast.Call):
                f = node.func
                name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
                assert name not in banned, f"{path}: {name}()"


# -- the systemd unit --------------------------------------------------------------------------
def test_unit_exposure_is_low() -> None:
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed (Debian package systemd)")
    r = subprocess.run(
        [tool, "security", "--offline=yes", "--no-pager", str(UNIT)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    if "--offline" in r.stderr and r.returncode != 0:
        pytest.skip(f"this systemd-analyze cannot analyse offline: {r.stderr.strip()}")
    m = re.search(r"Overall exposure level for \S+: (\d+\.\d+)", r.stdout)
    assert m, r.stdout + r.stderr
    assert float(m.group(1)) <= MAX_EXPOSURE, r.stdout


def test_metrics_server_is_not_reachable_on_other_addresses(tmp_path: Path) -> None:
    """Connecting to the host's non-loopback address fails while 127.0.0.1 answers."""
    others = [
        a
        for a in {i[4][0] for i in socket.getaddrinfo(socket.gethostname(), None, socket.AF_INET)}
        if not a.startswith("127.")
    ]
    if not others:
        pytest.skip("this host has no non-loopback IPv4 address")
    port = free_tcp_port()
    p = start_monitor(
        ["--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--metrics", str(port)],
        env={"FDI_MODEL_MODELS_DIR": str(_models(tmp_path))},
    )
    try:
        wait_ready(p)
        with socket.create_connection(("127.0.0.1", port), timeout=5):
            pass
        with pytest.raises(OSError), socket.create_connection((others[0], port), timeout=2):
            pass
    finally:
        stop_process(p)


@pytest.mark.parametrize("vehicle_key", [KEY, None, bytes(32)])
def test_live_signing_rejects_unsigned_and_forged_vehicles(
    tmp_path: Path, vehicle_key: bytes | None
) -> None:
    """With link.signing_key_file set, a vehicle signing with the key is monitored; one sending
    unsigned or signed with another key is never taken for the vehicle."""
    keyfile = tmp_path / "signing.key"
    keyfile.write_text(KEY.hex())
    port = free_udp_port()
    p = start_monitor(
        [
            "--connect",
            f"udpin:127.0.0.1:{port}",
            "--model",
            str(_models(tmp_path) / "hexa-x-rpm.onnx"),
        ],
        env={"FDI_LINK_SIGNING_KEY_FILE": str(keyfile)},
    )
    wait_ready(p)
    v = FakeVehicle(port, speed=8.0, duration_s=12.0, signing_key=vehicle_key).start()
    v.join(30.0)
    rc, _, err, _ = stop_process(p)
    v.stop()
    assert rc == 0, err
    if vehicle_key == KEY:
        assert "vehicle: system 1" in err
        assert v.got.named, "no NAMED_VALUE_FLOAT from the monitor"
    else:
        assert "vehicle: system" not in err
        assert not v.got.named
