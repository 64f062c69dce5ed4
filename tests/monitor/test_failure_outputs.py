"""What the daemon says of a failed motor: STATUSTEXT, NAMED_VALUE_FLOAT and Prometheus, apart
from the blade-damage messages."""

from __future__ import annotations

from prometheus_client import CollectorRegistry, generate_latest

from monitor.daemon import mavout
from monitor.daemon.link import mavlink2
from monitor.daemon.metrics import Metrics
from monitor.model.failure import KIND_CODE, Failure


def test_failure_statustext_is_critical_and_distinct_from_damage() -> None:
    sev, text = mavout.failure_text(Failure(3, "dead", 20.2, "RPM").text)
    assert (sev, text) == (mavlink2.MAV_SEVERITY_CRITICAL, "FDI: motor 3 failed (dead)")
    assert "damage" not in text
    longest = Failure(6, "intermittent", 1.0, "").text
    assert len(longest) <= 50 and mavout.statustext(sev, longest).text == longest


def test_failure_named_values() -> None:
    none = {m.name: m.value for m in mavout.failure_values(1000, [])}
    assert none == {"FDI_FAIL": 0.0, "FDI_FAILN": 0.0}
    two = {m.name: m.value for m in mavout.failure_values(1000, [4, 1])}
    assert two == {"FDI_FAIL": 4.0, "FDI_FAILN": 2.0}


def test_rotor_failed_metric_per_rotor() -> None:
    reg = CollectorRegistry()
    m = Metrics(reg)
    text = generate_latest(reg).decode()
    assert 'fdi_rotor_failed{rotor="3"} 0.0' in text
    m.set_failed(3, KIND_CODE["dead"])
    text = generate_latest(reg).decode()
    assert 'fdi_rotor_failed{rotor="3"} 1.0' in text
    assert 'fdi_rotor_failure_kind{rotor="3"} 1.0' in text
    assert 'fdi_rotor_failed{rotor="2"} 0.0' in text
    m.set_failed(3, 0)
    assert 'fdi_rotor_failed{rotor="3"} 0.0' in generate_latest(reg).decode()
