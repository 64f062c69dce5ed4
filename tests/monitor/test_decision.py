"""The alert rule: thresholds, hysteresis, minimum durations, UNKNOWN on invalid input."""

from __future__ import annotations

import numpy as np
import pytest

from monitor.decision import (
    AlertRule,
    DecisionConfig,
    MonitorState,
    RotorState,
    SeverityFilter,
    most_damaged_rotor,
    run_alert_rule,
    smooth_series,
)
from monitor.errors import ConfigError

CFG = DecisionConfig(
    warning_severity=0.05,
    critical_severity=0.15,
    hysteresis=0.02,
    warning_min_s=2.0,
    critical_min_s=2.0,
    clear_min_s=5.0,
)


def _series(values: list[tuple[float, float]], rate_hz: float = 10.0) -> tuple[np.ndarray, ...]:
    """Piecewise-constant severity on rotor 3 of 6: [(duration_s, severity), ...]."""
    parts = [np.full(int(round(d * rate_hz)), s) for d, s in values]
    sev3 = np.concatenate(parts)
    t = np.arange(sev3.shape[0]) / rate_hz
    sev = np.zeros((t.shape[0], 6))
    sev[:, 2] = sev3
    return t, sev


def test_healthy_series_raises_nothing() -> None:
    t, sev = _series([(60.0, 0.01)])
    out = run_alert_rule(CFG, t, sev)
    assert out.transitions == ()
    assert np.all(out.rotor_states == 0)
    assert np.all(out.monitor_states == MonitorState.HEALTHY.value)


def test_warning_needs_minimum_duration() -> None:
    # 1.5 s above the warning threshold: too short
    t, sev = _series([(10.0, 0.0), (1.5, 0.08), (10.0, 0.0)])
    assert run_alert_rule(CFG, t, sev).transitions == ()
    # 3 s above: an alert 2 s after the rise
    t, sev = _series([(10.0, 0.0), (3.0, 0.08), (10.0, 0.0)])
    out = run_alert_rule(CFG, t, sev)
    first = out.alerts[0]
    assert first.rotor == 3 and first.new is RotorState.SUSPECT
    assert first.t_s == pytest.approx(12.0)
    assert out.first_alert_s(3) == pytest.approx(12.0)
    assert out.first_alert_s(1) is None


def test_critical_then_clear_with_hysteresis() -> None:
    t, sev = _series([(10.0, 0.0), (10.0, 0.20), (10.0, 0.14), (10.0, 0.12), (20.0, 0.0)])
    out = run_alert_rule(CFG, t, sev)
    kinds = [(tr.old, tr.new) for tr in out.transitions]
    # 0.20 for 2 s: straight to FAULT; 0.14 is inside the hysteresis band (> 0.13): stays FAULT;
    # 0.12 < 0.13 for 5 s: down to SUSPECT; 0.0 for 5 s: HEALTHY
    assert kinds == [
        (RotorState.HEALTHY, RotorState.FAULT),
        (RotorState.FAULT, RotorState.SUSPECT),
        (RotorState.SUSPECT, RotorState.HEALTHY),
    ]
    times = [tr.t_s for tr in out.transitions]
    assert times == pytest.approx([12.0, 35.0, 45.0])
    assert [tr.is_alert for tr in out.transitions] == [True, False, False]
    assert len(out.alerts) == 1


def test_flicker_around_threshold_does_not_alert() -> None:
    t = np.arange(600) / 10.0
    sev = np.zeros((600, 6))
    sev[:, 0] = np.where(np.arange(600) % 10 < 5, 0.06, 0.04)  # 0.5 s above, 0.5 s below
    assert run_alert_rule(CFG, t, sev).transitions == ()


def test_invalid_updates_give_unknown_and_restart_timers() -> None:
    rule = AlertRule(CFG, 6)
    sev = np.zeros(6)
    sev[3] = 0.08
    d = rule.update(0.0, sev, True)
    assert d.monitor_state is MonitorState.HEALTHY and d.monitor_changed
    d = rule.update(1.5, sev, True)
    d = rule.update(1.6, None, False)
    assert d.monitor_state is MonitorState.UNKNOWN and d.monitor_changed
    assert d.rotor_states == (RotorState.HEALTHY,) * 6
    # the gap restarted the 2 s timer: 1.0 s after coming back is not enough
    rule.update(2.0, sev, True)
    d = rule.update(3.0, sev, True)
    assert d.transitions == ()
    d = rule.update(4.0, sev, True)
    assert [tr.rotor for tr in d.transitions] == [4]
    assert d.monitor_state is MonitorState.SUSPECT


def test_fault_survives_unknown_and_nan_is_unknown() -> None:
    rule = AlertRule(CFG, 6)
    sev = np.full(6, 0.2)
    rule.update(0.0, sev, True)
    rule.update(3.0, sev, True)
    assert rule.rotor_states == (RotorState.FAULT,) * 6
    sev[0] = np.nan
    d = rule.update(4.0, sev, True)
    assert d.monitor_state is MonitorState.UNKNOWN
    assert d.rotor_states == (RotorState.FAULT,) * 6  # missing data does not clear a fault


def test_valid_mask_in_series() -> None:
    t, sev = _series([(30.0, 0.1)])
    valid = np.zeros(t.shape[0], dtype=bool)
    out = run_alert_rule(CFG, t, sev, valid)
    assert out.transitions == ()
    assert np.all(out.monitor_states == MonitorState.UNKNOWN.value)


def test_most_damaged_rotor() -> None:
    states = (RotorState.HEALTHY, RotorState.SUSPECT, RotorState.HEALTHY, RotorState.FAULT)
    assert most_damaged_rotor([0.3, 0.06, 0.0, 0.2], states) == 4
    assert most_damaged_rotor([0.3, 0.06, 0.0, 0.2], (RotorState.HEALTHY,) * 4) == 0


@pytest.mark.parametrize(
    ("kwargs", "key"),
    [
        ({"warning_severity": -0.1}, "decision.warning_severity"),
        ({"critical_severity": 0.01}, "decision.critical_severity"),
        ({"hysteresis": 0.06}, "decision.hysteresis"),
        ({"clear_min_s": float("nan")}, "decision.clear_min_s"),
        ({"warning_min_s": "2"}, "decision.warning_min_s"),
        ({"smooth_s": -1.0}, "decision.smooth_s"),
        ({"smooth_s": 100.0}, "decision.smooth_s"),
    ],
)
def test_bad_config_names_key(kwargs: dict[str, object], key: str) -> None:
    with pytest.raises(ConfigError, match=key):
        DecisionConfig(**kwargs)  # type: ignore[arg-type]


def test_shape_errors() -> None:
    with pytest.raises(ValueError, match="severity"):
        run_alert_rule(CFG, np.arange(5), np.zeros((4, 6)))
    with pytest.raises(ValueError, match="rotors"):
        AlertRule(CFG, 6).update(0.0, np.zeros(4), True)


def test_filter_averages_the_last_smooth_s_seconds() -> None:
    rng = np.random.default_rng(3)
    t = np.round(np.arange(60) * 0.1, 6)
    t[30:] += 5.0  # a gap longer than the average: nothing from before it survives
    sev = rng.uniform(0.0, 0.2, (60, 6))
    got, lo, hi = smooth_series(1.0, t, sev, np.maximum(sev - 0.02, 0.0), sev + 0.02)
    for i in range(60):  # an independent causal mean: estimates less than 1 s old
        keep = (t <= t[i]) & (t[i] - t < 1.0 - 1e-6)
        np.testing.assert_allclose(got[i], sev[keep].mean(axis=0), rtol=1e-6)
        np.testing.assert_allclose(hi[i] - got[i], 0.02, atol=1e-6)
        np.testing.assert_allclose(lo[i], np.maximum(got[i] - 0.02, 0.0), atol=1e-6)
    assert np.sum((t <= t[29]) & (t[29] - t < 1.0 - 1e-6)) == 10  # ten windows at 10 Hz
    np.testing.assert_array_equal(got[30], sev[30].astype(np.float32))  # after the gap
    np.testing.assert_array_equal(smooth_series(0.0, t, sev)[0], sev.astype(np.float32))


def test_filter_resets_on_request_and_when_time_goes_back() -> None:
    f = SeverityFilter(1.0)
    one, two = np.full(6, 0.1), np.full(6, 0.3)
    f.update(0.0, one, one, one)
    assert f.update(0.1, two, two, two)[0][0] == pytest.approx(0.2)
    f.reset()
    assert f.update(0.2, one, one, one)[0][0] == pytest.approx(0.1)
    assert f.update(0.1, two, two, two)[0][0] == pytest.approx(0.3)  # a new segment


def test_a_model_card_raises_the_levels_unless_the_config_says_not() -> None:
    """``alert_levels`` on a card replace the config's warning level and averaging; the critical
    level is lifted to the warning level; ``from_model: false`` keeps the config's."""
    cfg = DecisionConfig(hysteresis=0.01)
    got = cfg.for_model({"warning_severity": 0.2, "smooth_s": 10, "chosen_on": "validation"})
    assert (got.warning_severity, got.critical_severity, got.smooth_s) == (0.2, 0.2, 10.0)
    assert got.hysteresis == 0.01 and got.warning_min_s == cfg.warning_min_s
    assert cfg.for_model({}) is cfg
    off = DecisionConfig(from_model=False)
    assert off.for_model({"warning_severity": 0.2}) is off
    with pytest.raises(ConfigError, match="alert_levels"):
        cfg.for_model({"warning_severity": "high"})
    with pytest.raises(ConfigError, match="smooth_s"):
        cfg.for_model({"smooth_s": 100.0})
