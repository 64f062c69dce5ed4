"""Config: YAML into frozen dataclasses, validation naming keys, precedence CLI > env > file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
import yaml

from monitor.daemon.config import (
    MonitorConfig,
    as_dict,
    cli_overrides,
    config_path,
    load_config,
)
from monitor.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "deploy" / "fdi-monitor.example.yaml"


def _uncomment(text: str) -> str:
    lines = []
    for line in text.splitlines():
        if line.startswith("##") or not line.strip():
            continue
        assert line.startswith("# "), f"example line neither a key nor a note: {line!r}"
        lines.append(line[2:])
    return "\n".join(lines) + "\n"


def test_example_file_lists_every_key_at_default() -> None:
    data = yaml.safe_load(_uncomment(EXAMPLE.read_text()))
    assert data == as_dict(MonitorConfig())
    # and as a file it loads to the defaults exactly
    assert yaml.safe_load(EXAMPLE.read_text()) is None  # all commented out


def test_defaults_and_frozen() -> None:
    cfg = load_config(None, environ={})
    assert cfg == MonitorConfig()
    assert cfg.link.component_id == 191
    assert cfg.output.named_value_hz == 2.0
    assert cfg.replay.factor is None
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.link.url = "x"  # type: ignore[misc]


def test_precedence_cli_env_file(tmp_path: Path) -> None:
    f = tmp_path / "c.yaml"
    f.write_text(
        "decision:\n  warning_severity: 0.07\n  clear_min_s: 9\n"
        "link:\n  url: udpin:0.0.0.0:14550\n  stale_s: 2\nreplay:\n  speed: 5\n"
    )
    env = {"FDI_DECISION_WARNING_SEVERITY": "0.08", "FDI_LINK_HEARTBEAT_HZ": "2"}
    cli = cli_overrides({"decision.warning_severity": "0.09", "link.url": None})
    cfg = load_config(f, environ=env, cli=cli)
    assert cfg.decision.warning_severity == 0.09  # CLI over env over file
    assert cfg.decision.clear_min_s == 9.0  # file over default (int accepted as float)
    assert cfg.link.heartbeat_hz == 2.0  # env
    assert cfg.link.url == "udpin:0.0.0.0:14550"  # file (the CLI gave None)
    assert cfg.link.stale_s == 2.0
    assert cfg.replay.factor == 5.0
    cfg2 = load_config(f, environ={"FDI_DECISION_WARNING_SEVERITY": "0.08"})
    assert cfg2.decision.warning_severity == 0.08


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("decision:\n  warning_severity: high\n", "decision.warning_severity"),
        ("decision:\n  critical_severity: 0.01\n", "decision.critical_severity"),
        ("link:\n  component_id: 300\n", "link.component_id"),
        ("link:\n  heartbeat_hz: -1\n", "link.heartbeat_hz"),
        ("link:\n  queue_size: 1.5\n", "link.queue_size"),
        ("link:\n  nope: 1\n", "link.nope"),
        ("extra: 1\n", "extra"),
        ("metrics:\n  listen: localhost:http\n", "metrics.listen"),
        ("replay:\n  speed: fast\n", "replay.speed"),
        ("model:\n  stride: 0\n", "model.stride"),
        ("log_level: LOUD\n", "log_level"),
        ("link: 3\n", "link"),
        ("link:\n  system_id: 256\n", "link.system_id"),
        ("failure:\n  rpm_collapse_ratio: -0.1\n", "failure.rpm_collapse_ratio"),
        ("failure:\n  confirm_samples: 0\n", "failure.confirm_samples"),
        ("failure:\n  nope: 1\n", "failure.nope"),
        ("failure:\n  demand_window: 2\n", "failure.demand_window"),
    ],
)
def test_bad_values_name_their_key(tmp_path: Path, text: str, key: str) -> None:
    f = tmp_path / "bad.yaml"
    f.write_text(text)
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        load_config(f, environ={})


def test_failure_rules_are_configured(tmp_path: Path) -> None:
    """The motor-failure thresholds come from the config's ``failure`` section (and the
    environment), as the daemon hands them to its detector."""
    f = tmp_path / "f.yaml"
    f.write_text("failure:\n  rpm_collapse_ratio: 0.3\n  held_samples: 8\n")
    cfg = load_config(f, environ={"FDI_FAILURE_ENABLED": "false"})
    assert cfg.failure.rpm_collapse_ratio == 0.3
    assert cfg.failure.held_samples == 8
    assert cfg.failure.enabled is False
    assert load_config(None, environ={}).failure.confirm_samples == 2


def test_bad_env_and_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="FDI_LINK_NOPE"):
        load_config(None, environ={"FDI_LINK_NOPE": "1"})
    with pytest.raises(ConfigError, match="link.baud"):
        load_config(None, environ={"FDI_LINK_BAUD": "fast"})
    with pytest.raises(ConfigError, match="not valid YAML"):
        f = tmp_path / "x.yaml"
        f.write_text("a: [1,\n")
        load_config(f, environ={})
    with pytest.raises(ConfigError, match="missing.yaml"):
        load_config(tmp_path / "missing.yaml", environ={})
    f = tmp_path / "list.yaml"
    f.write_text("- 1\n")
    with pytest.raises(ConfigError, match="top level"):
        load_config(f, environ={})


def test_metrics_listen_defaults_to_loopback() -> None:
    cfg = load_config(None, environ={"FDI_METRICS_LISTEN": "9200"})
    assert cfg.metrics.address == ("127.0.0.1", 9200)


def test_config_path_choice(tmp_path: Path) -> None:
    assert config_path("a.yaml", {"FDI_CONFIG": "b.yaml"}) == Path("a.yaml")
    assert config_path(None, {"FDI_CONFIG": "b.yaml"}) == Path("b.yaml")
