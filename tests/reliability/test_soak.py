"""Soak, the short form of ``make test`` (the long form, 24 flight-hours replayed and an hour
live, is ``python tests/reliability/soak.py``; figures in docs/reliability.md): RSS growth after
warm-up within 5 MB, no drift of the CPU time a pass or a vehicle second costs (wall time and
latency also count what a loaded machine gives to other processes), counters consistent."""

from __future__ import annotations

from pathlib import Path

import pytest
from soak import live_soak, replay_soak

from training.fixtures import make_test_model

RSS_GROWTH_MB = 5.0


@pytest.fixture(scope="module")
def models(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("models")
    make_test_model(d / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    return d


def test_streaming_replay_of_many_flights(models: Path) -> None:
    r = replay_soak(0.1, models, "100000")  # 6 minutes of flights in one stream
    assert r["rss_growth_after_warmup_mb"] <= RSS_GROWTH_MB, r  # type: ignore[operator]
    assert r["pass_cpu_s_last_quarter"] <= 2 * r["pass_cpu_s_first_quarter"] + 0.05, r  # type: ignore[operator]
    assert r["evaluations"] == r["engine_evaluations"]
    assert r["engine_valid"] + r["engine_unknown"] == r["engine_evaluations"]  # type: ignore[operator]
    assert r["alerts"] >= r["passes"] // 2  # type: ignore[operator]  # rotor 4 found flight after flight


def test_batch_replays(models: Path) -> None:
    r = replay_soak(0.06, models, "max")
    assert r["rss_growth_after_warmup_mb"] <= RSS_GROWTH_MB, r  # type: ignore[operator]
    assert r["alerts"] == 2 * r["passes"], r  # type: ignore[operator]  # every pass alike
    assert r["valid"] == r["passes"] * r["engine_valid"], r  # type: ignore[operator]


def test_live_accelerated(models: Path) -> None:
    r = live_soak(150.0, 10.0, models / "hexa-x-rpm.onnx")  # 15 s: a third of a core keeps up
    assert r["rc"] == 0, r
    assert r["rss_growth_after_warmup_mb"] <= RSS_GROWTH_MB, r  # type: ignore[operator]
    first, last = r["cpu_ms_per_vehicle_s_first_quarter"], r["cpu_ms_per_vehicle_s_last_quarter"]
    assert first is not None and last is not None
    assert last <= 2 * first + 5, r  # type: ignore[operator]  # no drift of the daemon's own cost
    assert r["latency_ms_last_quarter"] is not None
    assert r["latency_ms_last_quarter"] <= 2000, r  # type: ignore[operator]  # kept up with the link
    assert r["alert_texts"] >= 1
