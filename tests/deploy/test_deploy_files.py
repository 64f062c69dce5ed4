"""deploy/: the systemd unit passes systemd-analyze verify; dashboard and scrape config are sound."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[2]
DEPLOY = ROOT / "deploy"
UNIT = DEPLOY / "fdi-monitor.service"
INSTALLED = "/opt/fdi-monitor/.venv/bin/fdi-monitor"


def _directives(text: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for line in text.splitlines():
        if "=" in line and not line.startswith(("#", "[")):
            k, _, v = line.partition("=")
            out[k.strip()] = v.strip()
    return out


def test_unit_has_the_required_hardening() -> None:
    d = _directives(UNIT.read_text())
    assert d["Type"] == "notify"
    assert d["Restart"] == "on-failure"
    assert d.get("DynamicUser") == "yes" or d.get("User")
    assert d["ProtectSystem"] == "strict"
    assert d["NoNewPrivileges"] == "yes"
    assert d["SupplementaryGroups"] == "dialout"
    assert d["ExecReload"] == "/bin/kill -HUP $MAINPID"
    assert int(d["WatchdogSec"]) > 0
    assert d["ExecStart"].startswith(INSTALLED)


def test_unit_passes_systemd_analyze_verify(tmp_path: Path) -> None:
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed (Debian package systemd)")
    exe = ROOT / ".venv" / "bin" / "fdi-monitor"
    assert exe.exists()
    unit = tmp_path / "fdi-monitor.service"  # ExecStart must exist: point it at this checkout
    unit.write_text(UNIT.read_text().replace(INSTALLED, str(exe)))
    r = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "fdi-monitor.service" not in r.stdout + r.stderr, r.stdout + r.stderr


def test_unit_verify_catches_a_broken_unit(tmp_path: Path) -> None:
    tool = shutil.which("systemd-analyze")
    if tool is None:
        pytest.skip("systemd-analyze is not installed (Debian package systemd)")
    unit = tmp_path / "fdi-monitor.service"
    unit.write_text(UNIT.read_text())  # ExecStart points at the install path, absent here
    r = subprocess.run([tool, "verify", str(unit)], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0


def dashboard_exprs() -> list[str]:
    dash = json.loads((DEPLOY / "grafana-dashboard.json").read_text())
    return [t["expr"] for p in dash["panels"] for t in p.get("targets", [])]


def test_dashboard_covers_the_metrics() -> None:
    exprs = " ".join(dashboard_exprs())
    for metric in (
        "fdi_rotor_severity_ratio",
        "fdi_rotor_state",
        "fdi_monitor_state",
        "fdi_inference_seconds_bucket",
        "fdi_stream_age_seconds",
        "fdi_parse_errors_total",
        "fdi_messages_total",
        "fdi_window_fill_ratio",
        "fdi_in_flight_baseline_state",
        "fdi_model_info",
        "fdi_alerts_total",
        "fdi_rotor_failed",
        "fdi_rotor_failure_kind",
    ):
        assert re.search(rf"\b{metric}\b", exprs), metric


def test_dashboard_names_each_failure_kind() -> None:
    dash = json.loads((DEPLOY / "grafana-dashboard.json").read_text())
    panel = next(p for p in dash["panels"] if p["targets"][0]["expr"] == "fdi_rotor_failure_kind")
    names = panel["fieldConfig"]["defaults"]["mappings"][0]["options"]
    assert {k: v["text"] for k, v in names.items()} == {
        "0": "OK",
        "1": "DEAD",
        "2": "STUCK",
        "3": "INTERMITTENT",
        "4": "FORCED",
    }
    from monitor.model.failure import KIND_CODE

    assert {str(c): k.upper() for k, c in KIND_CODE.items()} == {
        k: v for k, v in ((k, v["text"]) for k, v in names.items()) if k != "0"
    }
    ids = [p["id"] for p in dash["panels"]]
    assert len(ids) == len(set(ids))


def test_scrape_config_targets_loopback() -> None:
    cfg = yaml.safe_load((DEPLOY / "prometheus.yml").read_text())
    jobs = {j["job_name"]: j for j in cfg["scrape_configs"]}
    targets = jobs["fdi-monitor"]["static_configs"][0]["targets"]
    assert targets == ["127.0.0.1:9108"]
