"""``monitor.pipeline.plausibility.InputCheck`` channel by channel, on synthetic samples."""

from __future__ import annotations

import math
import tracemalloc

import pytest

from monitor.errors import ConfigError
from monitor.logs.logdata import Sample
from monitor.pipeline.plausibility import MAX_INTERVALS, InputCheck, PlausibilityConfig

RPM = tuple((f"esc{k}", "rpm") for k in range(1, 5))
PWM = tuple(("motors", f"c{k}") for k in range(1, 5))


def hover(check: InputCheck, t0: float, t1: float, rpm: list[float] | None = None) -> None:
    """Rotors at about 5000 rpm (changing), body rates changing, armed, at 10 Hz."""
    check.push(Sample("armed", t0, {"armed": 1.0}))
    t = t0
    while t < t1:
        base = rpm or [5000.0 + 20 * math.sin(t + k) for k in range(4)]
        for k, r in enumerate(base):
            check.push(Sample(f"esc{k + 1}", t, {"rpm": r}))
        check.push(Sample("rates", t, {"p": 0.01 * math.sin(3 * t), "q": 0.0, "r": 0.0}))
        t = round(t + 0.1, 6)


def test_healthy_hover_is_plausible() -> None:
    c = InputCheck(RPM, "rpm", norm=(5000.0, 1000.0))
    hover(c, 0.0, 60.0)
    assert c.reason_at(59.9) == "" and c.counts == {}


def test_frozen_rotor_after_the_bound() -> None:
    c = InputCheck(RPM, "rpm")
    hover(c, 0.0, 20.0, rpm=[5000.0, 5001.0, 4999.0, 5002.0])  # every ESC stuck
    assert c.reason_at(4.9) == ""
    assert "rotor 1 ESC rpm unchanged at 5000 for more than 5 s" in c.reason_at(5.2)


def test_frozen_body_rates() -> None:
    c = InputCheck(RPM, "rpm")
    c.push(Sample("armed", 0.0, {"armed": 1.0}))
    for i in range(40):
        t = i * 0.1
        for k in range(4):
            c.push(Sample(f"esc{k + 1}", t, {"rpm": 5000.0 + 10 * math.sin(t + k)}))
        c.push(Sample("rates", t, {"p": 0.01, "q": 0.02, "r": 0.0}))
    assert "body rates unchanged" in c.reason_at(3.9)
    assert c.reason_at(1.0) == ""


def test_pwm_outside_mot_pwm_range() -> None:
    c = InputCheck(PWM, "pwm", params={"MOT_PWM_MIN": 1100.0, "MOT_PWM_MAX": 1900.0})
    c.push(Sample("armed", 0.0, {"armed": 1.0}))
    for i in range(20):
        t = i * 0.1
        vals = {f"c{k}": 1500.0 + i + k for k in range(1, 5)}
        if i >= 10:
            vals["c3"] = 2100.0 + i
        c.push(Sample("motors", t, vals))
    assert c.reason_at(0.9) == ""
    assert "rotor 3 motor output 2110 us outside MOT_PWM_MIN..MAX (1100-1900 us)" in c.reason_at(
        1.0
    )


def test_saturated_output_is_not_frozen() -> None:
    c = InputCheck(PWM, "pwm", params={"MOT_PWM_MIN": 1000.0, "MOT_PWM_MAX": 2000.0})
    c.push(Sample("armed", 0.0, {"armed": 1.0}))
    for i in range(200):
        vals = {f"c{k}": 1500.0 + 30 * math.sin(i / 10 + k) for k in range(1, 5)}
        vals["c1"] = 2000.0  # pinned at MOT_PWM_MAX: saturated (a failing rotor), not frozen
        c.push(Sample("motors", i * 0.1, vals))
    assert c.reason_at(19.9) == ""


def test_time_backwards_and_events_hold_one_window() -> None:
    c = InputCheck(RPM, "rpm", window_s=10.0)
    hover(c, 0.0, 5.0)
    c.push(Sample("rates", 4.0, {"p": 0.0, "q": 0.0, "r": 0.0}))
    assert "rates time went backwards" in c.reason_at(4.95)
    assert c.reason_at(4.0 + 10.0 + 0.01) == ""
    c.note(20.0, "reboot", "vehicle rebooted")
    assert c.reason_at(19.9) == ""  # causal: nothing before the event
    assert "vehicle rebooted" in c.reason_at(25.0)
    assert c.reason_at(30.01) == ""


def test_nan_in_a_state_field() -> None:
    c = InputCheck(RPM, "rpm")
    c.push(Sample("attitude", 1.0, {"roll": math.nan, "pitch": 0.0, "yaw": 0.0}))
    assert "attitude roll not finite" in c.reason_at(1.0)
    c.push(Sample("esc2", 1.1, {"rpm": math.inf}))
    assert "rotor 2 ESC rpm not finite" in c.reason_at(1.1)


def test_intervals_stay_bounded_on_a_flapping_input() -> None:
    """A channel flapping between good and bad for a long run: bounded memory (streaming)."""
    c = InputCheck(RPM, "rpm", window_s=0.01, cfg=PlausibilityConfig(hold_s=0.001))
    tracemalloc.start()
    for i in range(20_000):
        t = i * 0.1
        c.push(Sample("esc1", t, {"rpm": math.nan if i % 2 else 5000.0}))
        if i == 1000:
            first, _ = tracemalloc.get_traced_memory()
    now, _ = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    assert sum(len(q) for q in c._closed.values()) <= MAX_INTERVALS
    assert now - first < 2_000_000


@pytest.mark.parametrize(
    ("kw", "words"),
    [
        ({"frozen_rotor_s": -1.0}, "frozen_rotor_s"),
        ({"domain_z": math.nan}, "domain_z"),
        ({"enabled": "yes"}, "enabled"),
        ({"rpm_max": "x"}, "rpm_max"),
    ],
)
def test_config_names_the_bad_field(kw: dict[str, object], words: str) -> None:
    with pytest.raises(ConfigError, match=f"plausibility.{words}"):
        PlausibilityConfig(**kw)  # type: ignore[arg-type]
