"""Metrics: the exporter's content, and a real Prometheus server scraping the live daemon, with
every PromQL expression of the Grafana dashboard answered through Prometheus' HTTP API."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest
from daemon_helpers import FakeVehicle, free_tcp_port, free_udp_port, start_monitor, stop_process
from prometheus_client import CollectorRegistry, generate_latest

from monitor.daemon.metrics import Metrics
from monitor.decision import MonitorState, RotorState
from training.fixtures import make_test_model

ROOT = Path(__file__).resolve().parents[2]
PROMETHEUS = shutil.which("prometheus") or "/usr/bin/prometheus"


def _get(url: str, timeout: float = 2.0) -> bytes:
    with urllib.request.urlopen(url, timeout=timeout) as r:  # noqa: S310 (127.0.0.1 only)
        data: bytes = r.read()
        return data


def test_metrics_content_on_a_fresh_registry() -> None:
    reg = CollectorRegistry()
    m = Metrics(reg)
    m.count_message("ATTITUDE")
    m.count_message("SOMETHING_ELSE")
    m.set_rotors([0.0, 0.1, 0.0, 0.0, 0.0, 0.0], (RotorState.HEALTHY,) * 6, MonitorState.HEALTHY)
    m.alert(2, "warning")
    m.set_model("tiny", "1", "rpm")
    m.set_model("tiny", "2", "rpm")  # only the current model is exported
    text = generate_latest(reg).decode()
    assert 'fdi_messages_total{type="ATTITUDE"} 1.0' in text
    assert 'fdi_messages_total{type="other"} 1.0' in text
    assert 'fdi_rotor_severity_ratio{rotor="2"} 0.1' in text
    assert 'fdi_alerts_total{level="warning",rotor="2"} 1.0' in text
    assert 'fdi_alerts_total{level="critical",rotor="6"} 0.0' in text
    assert 'fdi_model_info{channel="rpm",name="tiny",version="2"} 1.0' in text
    assert 'version="1"' not in text
    m.set_rotors(None, (RotorState.HEALTHY,) * 6, MonitorState.UNKNOWN)
    text = generate_latest(reg).decode()
    assert 'fdi_rotor_state{rotor="1"} -1.0' in text  # UNKNOWN never reads healthy
    assert "fdi_monitor_state -1.0" in text
    assert 'fdi_rotor_severity_ratio{rotor="1"} NaN' in text


def _wait_target_up(url: str, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        try:
            targets = json.loads(_get(url))["data"]["activeTargets"]
        except OSError:
            targets = []
        if targets and targets[0]["health"] == "up":
            return
        time.sleep(0.3)
    raise AssertionError("Prometheus never scraped the daemon")


def _dashboard_exprs() -> list[str]:
    dash = json.loads((ROOT / "deploy" / "grafana-dashboard.json").read_text())
    return [t["expr"] for p in dash["panels"] for t in p.get("targets", [])]


def test_prometheus_scrapes_daemon_and_dashboard_queries_answer(tmp_path: Path) -> None:
    if not Path(PROMETHEUS).exists():
        pytest.skip("the prometheus binary is absent (Debian package prometheus)")
    model = make_test_model(tmp_path / "hexa-x-rpm.onnx")
    udp, metrics_port, prom_port = free_udp_port(), free_tcp_port(), free_tcp_port()
    mon = start_monitor(
        [
            "--connect",
            f"udpin:127.0.0.1:{udp}",
            "--model",
            str(model),
            "--metrics",
            f"127.0.0.1:{metrics_port}",
        ]
    )
    cfg = tmp_path / "prometheus.yml"
    cfg.write_text(
        "global:\n  scrape_interval: 1s\n  evaluation_interval: 1s\n"
        "scrape_configs:\n  - job_name: fdi-monitor\n    static_configs:\n"
        f"      - targets: ['127.0.0.1:{metrics_port}']\n"
    )
    prom = subprocess.Popen(
        [
            PROMETHEUS,
            f"--config.file={cfg}",
            f"--storage.tsdb.path={tmp_path / 'tsdb'}",
            f"--web.listen-address=127.0.0.1:{prom_port}",
            "--log.level=warn",
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    vehicle = FakeVehicle(udp, speed=4.0, duration_s=200.0, fault_rotor=2, fault_onset_s=12.0)
    try:
        # start the vehicle once Prometheus scrapes the daemon: increase() needs a sample
        # before the alert
        _wait_target_up(f"http://127.0.0.1:{prom_port}/api/v1/targets", 30.0)
        vehicle.start()
        api = f"http://127.0.0.1:{prom_port}/api/v1/query?query="
        missing: list[str] = []
        deadline = time.monotonic() + 40.0
        exprs = _dashboard_exprs()
        while time.monotonic() < deadline:
            time.sleep(1.0)
            try:
                answers = {e: json.loads(_get(api + urllib.parse.quote(e))) for e in exprs}
            except OSError:
                continue  # Prometheus still starting
            missing = [e for e, a in answers.items() if not a["data"]["result"]]
            alerted = answers["sum by (rotor, level) (increase(fdi_alerts_total[1h]))"]
            fired = [
                r for r in alerted["data"]["result"] if float(r["value"][1]) > 0 and r["metric"]
            ]
            if not missing and fired:
                break
        assert not missing, f"dashboard expressions without data: {missing}"
        assert {r["metric"]["rotor"] for r in fired} == {"2"}
        # the exporter itself is on 127.0.0.1 and speaks the Prometheus text format
        text = _get(f"http://127.0.0.1:{metrics_port}/metrics").decode()
        assert "fdi_inference_seconds_bucket" in text
    finally:
        vehicle.stop()
        prom.terminate()
        prom.wait(10)
        rc, _, err, _ = stop_process(mon)
    assert rc == 0, err
