"""monitor.model.calibrate: baseline fitting on synthetic healthy states, the YAML round trip, apply."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from monitor.errors import ConfigError, FdiError
from monitor.model.calibrate import Calibration, fit_calibration, steady_mask

NAMES = ("pn", "pe", "pd", "roll", "pitch", "yaw", "u", "v", "w", "p", "q", "r") + tuple(
    f"rotor{i}" for i in range(1, 7)
)
TRUE_SHARE = np.array([1.02, 0.99, 1.01, 0.98, 1.0, 1.0])


def _flight(seed: int, n: int = 600, gusty: bool = False, channel: str = "rpm") -> np.ndarray:
    rng = np.random.default_rng(seed)
    states = np.zeros((n, len(NAMES)))
    states[:, 9:12] = rng.normal(0, 0.03, (n, 3))
    if gusty:  # a third of the flight manoeuvres hard; those states must be ignored
        states[: n // 3, 9] = 0.6
        states[: n // 3, 12] *= 1.0
    level = 5000.0 * (1 + 0.05 * np.sin(np.arange(n) / 50.0))  # throttle changes over the flight
    rotor = level[:, None] * TRUE_SHARE[None, :] * (1 + rng.normal(0, 0.004, (n, 6)))
    if gusty:
        rotor[: n // 3] *= np.array([1.1, 0.9, 1.1, 0.9, 1.0, 1.0])
    if channel == "pwm":
        rotor = 1000.0 + rotor / 10.0  # effort above 1000 us, same shares
    states[:, 12:] = rotor
    return states


def test_steady_mask_rejects_manoeuvres() -> None:
    s = _flight(0, gusty=True)
    mask = steady_mask(s, NAMES)
    assert not mask[:200].any() and mask[200:].mean() > 0.9


@pytest.mark.parametrize("channel", ["rpm", "pwm"])
def test_fit_recovers_share_from_several_flights(channel: str) -> None:
    flights = [(_flight(i, gusty=(i == 1), channel=channel), f"f{i}") for i in range(3)]
    cal = fit_calibration(flights, NAMES, "hexa-x", channel)
    expect = TRUE_SHARE / np.exp(np.mean(np.log(TRUE_SHARE)))
    np.testing.assert_allclose(cal.share, expect, atol=1e-3)
    assert cal.n_flights == 3 and len(cal.flight_spread) == 6
    assert np.prod(cal.share) == pytest.approx(1.0, abs=1e-9)


def test_round_trip_and_apply(tmp_path: Path) -> None:
    cal = fit_calibration([(_flight(3), "a.bin")], NAMES, "hexa-x", "rpm")
    path = tmp_path / "airframe.yaml"
    cal.save(path)
    back = Calibration.load(path)
    np.testing.assert_allclose(back.share, cal.share, atol=1e-6)
    assert (back.frame, back.rotor_channel, back.sources) == ("hexa-x", "rpm", ("a.bin",))
    x = _flight(4)[None, :100].astype(np.float32)  # (1, T, F)
    y = back.apply(x, list(range(12, 18)))
    rel = np.log(y[0, :, 12:]).mean(axis=0)
    assert np.ptp(rel - rel.mean()) < 0.003  # rotors equalised after calibration
    np.testing.assert_array_equal(y[..., :12], x[..., :12])


def test_too_few_steady_states_is_error() -> None:
    s = _flight(0)
    s[:, 9] = 1.0
    with pytest.raises(FdiError, match="no flight had enough steady states"):
        fit_calibration([(s, "x")], NAMES, "hexa-x", "rpm")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("frame: hexa-x\nrotor_channel: rpm\n", "missing key 'share'"),
        ("frame: hexa-x\nrotor_channel: esc\nshare: [1, 1]\n", "rotor_channel"),
        ("frame: hexa-x\nrotor_channel: rpm\nshare: [1, 9]\n", "within"),
        ("[unclosed", "not valid YAML"),
    ],
)
def test_bad_calibration_file(tmp_path: Path, text: str, match: str) -> None:
    p = tmp_path / "c.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=match):
        Calibration.load(p)
