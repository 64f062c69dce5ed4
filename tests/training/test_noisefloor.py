"""``training.noisefloor``: the severity noise floor of the rotor channels, as read and with the
moment patterns projected out."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
from conftest import fake_trace, write_labelled

from monitor.pipeline.frames import frame_by_name
from training.noisefloor import directions, moment_free, report


def test_a_quad_has_no_moment_free_part_and_a_hexa_two_dimensions() -> None:
    """Collective, roll, pitch and yaw span a quad's four rotors; a hexa-X keeps two dimensions,
    in which every moment pattern is zero and each rotor keeps a third of its own share."""
    quad = moment_free(frame_by_name("quad-x"))
    assert np.allclose(quad, 0.0)
    assert directions(quad) is None
    hexa = frame_by_name("hexa-x")
    p = moment_free(hexa)
    assert np.linalg.matrix_rank(p) == 2
    assert np.allclose(np.diag(p), 1 / 3)
    for pattern in (
        [m.roll for m in hexa.motors],
        [m.pitch for m in hexa.motors],
        [m.yaw for m in hexa.motors],
        [1.0] * 6,
    ):
        assert np.allclose(p @ np.array(pattern), 0.0)
    u = directions(p)
    assert u is not None
    assert np.allclose(np.linalg.norm(u, axis=0), 1.0)


def _flight(folder: Path, name: str, seed: int, fault: tuple[int, float, float] | None) -> str:
    """A 45 s fake hexa-X flight whose rotor rpm wanders along the roll pattern (a slow moment on
    the airframe, 10 % of log share), and, with ``fault``, one rotor damaged from its onset."""
    trace = fake_trace(seed, duration_s=45.0, fault=fault)
    roll = np.array([m.roll for m in frame_by_name("hexa-x").motors])
    wander = 0.1 * np.sin(2 * np.pi * trace.t_s / 25.0 + seed)
    rpm = trace.esc_rpm * np.exp(wander[:, None] * roll[None, :])
    pwm = 1000.0 + 500.0 * rpm / 5200.0
    trace = dataclasses.replace(trace, rotor_rpm=rpm, esc_rpm=np.round(rpm), pwm_us=pwm)
    write_labelled(folder, name, trace, seed, fault, str(seed % 2), 45.0)
    return name


@pytest.fixture(scope="module")
def wandering(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("wander")
    names = [_flight(d, f"healthy{i}", 100 + i, None) for i in range(4)]
    names += [_flight(d, f"hurt{i}", 200 + i, (1 + i, 0.1, 22.0)) for i in range(4)]
    (d / "manifest.json").write_text(json.dumps({"flights": [{"name": n} for n in names]}))
    return d


def test_the_moment_free_floor_leaves_out_a_wander_along_the_roll_pattern(
    wandering: Path,
) -> None:
    """As read, the roll wander is noise on every rotor; moment-free it is gone, while the
    damaged rotor's rise is still seen, so the floor falls by more than tenfold."""
    r = report(wandering, None, "rpm")
    slopes = r["response_log_share_per_unit"]
    assert isinstance(slopes, dict)
    assert r["response_flights"] == 4
    assert slopes["as_read"] > 0.5
    assert slopes["moment_free"] > 0.1
    groups = r["groups"]
    assert isinstance(groups, dict)
    (row,) = groups.values()
    assert row["flights"] == 4
    as_read, free = row["as_read"]["within_floor_pct"], row["moment_free"]["within_floor_pct"]
    assert as_read > 1.0
    assert free < as_read / 10
