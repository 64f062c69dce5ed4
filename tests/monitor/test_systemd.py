"""systemd integration: READY/WATCHDOG/STOPPING through a test NOTIFY_SOCKET, SIGTERM, SIGHUP."""

from __future__ import annotations

import socket
import time
from pathlib import Path

from daemon_helpers import free_udp_port, start_monitor, stop_process

from monitor.daemon.sdnotify import Notifier


def _collect(sock: socket.socket, until: float, want: str | None = None) -> list[str]:
    got: list[str] = []
    while time.monotonic() < until:
        sock.settimeout(max(0.01, until - time.monotonic()))
        try:
            got.extend(sock.recv(4096).decode().splitlines())
        except TimeoutError:
            break
        if want is not None and want in got:
            break
    return got


def test_notify_ready_watchdog_stopping(tmp_path: Path) -> None:
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    try:
        p = start_monitor(
            ["--connect", f"udpin:127.0.0.1:{free_udp_port()}"],
            env={"NOTIFY_SOCKET": str(path), "WATCHDOG_USEC": "200000"},
        )
        got = _collect(sock, time.monotonic() + 10.0, "READY=1")
        assert "READY=1" in got, got
        got = _collect(sock, time.monotonic() + 0.6)
        assert got.count("WATCHDOG=1") >= 4  # every 0.1 s from the event loop
        rc, _, err, exit_s = stop_process(p)
        assert rc == 0, err
        assert exit_s < 2.0
        assert "STOPPING=1" in _collect(sock, time.monotonic() + 1.0, "STOPPING=1")
    finally:
        sock.close()


def test_sighup_reload_keeps_old_config_on_error(tmp_path: Path) -> None:
    """Each SIGHUP is sent once the daemon said READY=1 (its handlers are installed), and the
    test waits for the READY=1 that ends each reload: no fixed sleep."""
    cfg = tmp_path / "fdi.yaml"
    cfg.write_text("decision:\n  warning_severity: 0.05\n")
    path = tmp_path / "notify.sock"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(path))
    p = start_monitor(
        ["--connect", f"udpin:127.0.0.1:{free_udp_port()}", "--config", str(cfg)],
        env={"NOTIFY_SOCKET": str(path)},
    )
    try:
        assert "READY=1" in _collect(sock, time.monotonic() + 30.0, "READY=1")
        cfg.write_text("decision:\n  warning_severity: lots\n")
        p.send_signal(1)  # SIGHUP
        got = _collect(sock, time.monotonic() + 30.0, "READY=1")
        assert "RELOADING=1" in got and "READY=1" in got, got
        assert p.poll() is None, "a bad config on SIGHUP must not stop the daemon"
        cfg.write_text("decision:\n  warning_severity: 0.07\nmetrics:\n  listen: '0'\n")
        p.send_signal(1)
        got = _collect(sock, time.monotonic() + 30.0, "READY=1")
        assert "READY=1" in got, got
        assert p.poll() is None
    finally:
        rc, _, err, exit_s = stop_process(p)
        sock.close()
    assert rc == 0, err
    assert exit_s < 2.0
    assert "reload failed, keeping the old configuration: decision.warning_severity" in err
    assert "configuration reloaded" in err
    assert "metrics.listen changed" in err  # needs a restart, and says so


def test_notifier_without_socket_is_silent() -> None:
    n = Notifier.from_env({})
    assert not n.enabled and n.watchdog_interval_s is None
    assert n.ready() is False
    n2 = Notifier.from_env({"NOTIFY_SOCKET": "@fdi-test-none", "WATCHDOG_USEC": "4000000"})
    assert n2.watchdog_interval_s == 2.0
    assert n2.watchdog() is False  # nobody listens: logged, not raised
    n2.close()


def test_unknown_connection_is_a_one_line_error() -> None:
    p = start_monitor(["--connect", "bogus://x"])
    out, err = p.communicate(timeout=20.0)
    assert p.returncode == 2
    assert err.strip().splitlines()[-1].startswith("fdi-monitor: error: unsupported connection")
    assert "Traceback" not in err
