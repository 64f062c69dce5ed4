"""The bad-sensor cases of issue "Reliability and security", replayed through the daemon in both
paths (``--speed max``: the batch path; ``--speed 2000``: the streaming path, sample by sample):
each ends UNKNOWN with a reason naming the bad channel, never healthy, never a false alert."""

from __future__ import annotations

import asyncio
import io
import json
import math
from pathlib import Path

import pytest
from daemon_helpers import ROOT, start_monitor
from logmut import esc, mutate
from prometheus_client import CollectorRegistry

from monitor.daemon.config import cli_overrides, load_config
from monitor.daemon.live import Daemon
from monitor.daemon.replay import EXIT_NOTHING_JUDGED
from monitor.daemon.sdnotify import Notifier
from training.fixtures import make_test_model

FIXTURES = ROOT / "tests" / "fixtures" / "daemon"
FAULT_LOG = FIXTURES / "hover_r4_tip15_at15s.bin"
HEALTHY_LOG = FIXTURES / "hover_healthy.bin"
SHIPPED = ROOT / "models"
PATHS = ["max", "2000"]  # batch, streaming


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("models")
    make_test_model(d / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    make_test_model(d / "hexa-x-pwm.onnx", rotor_channel="pwm", bias=-0.03)
    return d


def replay(
    log: Path, models: Path, tmp: Path, speed: str, **cli: str
) -> tuple[Daemon, list[dict[str, object]], str, int]:
    out = tmp / f"{log.stem}-{speed}.jsonl"
    pairs = {
        "link.url": str(log),
        "model.models_dir": str(models),
        "output.jsonl": str(out),
        "replay.speed": speed,
        **cli,
    }
    cfg = load_config(None, environ={}, cli=cli_overrides(pairs))
    stdout = io.StringIO()
    d = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=stdout)
    rc = asyncio.run(d.run())
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    return d, lines, stdout.getvalue(), rc


def after(lines: list[dict[str, object]], t_s: float) -> list[dict[str, object]]:
    return [x for x in lines if float(x["t_s"]) >= t_s]  # type: ignore[arg-type]


def assert_unknown_from(lines: list[dict[str, object]], t_s: float, words: str) -> None:
    late = after(lines, t_s)
    assert late, "no evaluation after the fault"
    valid = [x for x in late if x["monitor_state"] != "UNKNOWN"]
    assert not valid, f"judged after the bad input: {valid[0]}"
    assert all("HEALTHY" not in x["rotor_states"] for x in late)  # type: ignore[operator]
    assert words in str(late[-1]["reason"]), late[-1]


@pytest.mark.parametrize("speed", PATHS)
def test_frozen_rpm_ends_unknown(models_dir: Path, tmp_path: Path, speed: str) -> None:
    """Hung ESC telemetry: every ESC repeats its value of t = 10 s while records keep coming.
    Rotor 4 loses its tip at 15 s; the monitor must not call it healthy."""
    held: dict[int, float] = {}

    def freeze(t: float, inst: int, rpm: float) -> float:
        if t < 10.0:
            return rpm
        return held.setdefault(inst, rpm)

    log = mutate(FAULT_LOG, tmp_path / "frozen.bin", "ESC", esc(freeze))
    d, lines, text, rc = replay(log, models_dir, tmp_path, speed)
    assert rc == 0, text
    assert_unknown_from(lines, 10.0 + 5.0 + 0.5, "unchanged at")
    assert "(the last judged state); UNKNOWN after it: implausible input" in text, text
    assert "not judged after it" in text, text
    assert d.summary.last is not None and d.summary.last.t_s <= 15.5


@pytest.mark.parametrize("shipped", [False, True], ids=["test-model", "shipped-model"])
@pytest.mark.parametrize("speed", PATHS)
def test_one_esc_at_zero_names_that_rotor(
    models_dir: Path, tmp_path: Path, speed: str, shipped: bool
) -> None:
    """ESC 3 reads 0 rpm from 18 s while its motor turns: UNKNOWN naming rotor 3, and no alert
    on the five others (the model reads every rotor channel, so none is judged)."""
    if shipped and not (SHIPPED / "hexa-x-rpm.onnx").exists():
        pytest.skip("the shipped models are absent")
    models_dir = SHIPPED if shipped else models_dir
    log = mutate(
        HEALTHY_LOG,
        tmp_path / "esc3zero.bin",
        "ESC",
        esc(lambda t, i, rpm: 0.0 if i == 2 and t >= 18.0 else rpm),
    )
    d, lines, text, rc = replay(log, models_dir, tmp_path, speed)
    assert rc == 0, text
    assert d.summary.alerts == [], text
    assert_unknown_from(lines, 18.6, "rotor 3 ESC rpm 0 while the other rotors spin")
    assert "rotor 3" in d.summary.judgement()


@pytest.mark.parametrize("factor", [4.0, 0.5])
@pytest.mark.parametrize("speed", PATHS)
def test_scaled_rpm_is_not_judged(tmp_path: Path, speed: str, factor: float) -> None:
    """A wrong pole count (every rpm x4 or x0.5): outside the shipped model's range, never read as
    healthy; the replay judged nothing, so it exits 3 with the reason."""
    if not (SHIPPED / "hexa-x-rpm.onnx").exists():
        pytest.skip("the shipped models are absent")
    log = mutate(HEALTHY_LOG, tmp_path / "scaled.bin", "ESC", esc(lambda t, i, r: r * factor))
    d, lines, text, rc = replay(log, SHIPPED, tmp_path, speed)
    assert rc == EXIT_NOTHING_JUDGED, text
    assert d.summary.valid == 0 and d.summary.alerts == []
    assert "outside the model's range" in text, text
    assert "no state judged" in text


def test_rpm_above_kv_times_voltage(models_dir: Path, tmp_path: Path) -> None:
    """With the motor KV known (920 rpm/V on 3 cells): x4 rpm is above KV x voltage."""
    log = mutate(HEALTHY_LOG, tmp_path / "x4.bin", "ESC", esc(lambda t, i, r: r * 4.0))
    d, lines, text, rc = replay(
        log, models_dir, tmp_path, "max", **{"plausibility.kv_rpm_per_v": "920"}
    )
    assert d.summary.valid == 0, text
    assert "above KV 920 x" in text, text


@pytest.mark.parametrize("speed", PATHS)
def test_esc2_nan_unknown_from_15s(models_dir: Path, tmp_path: Path, speed: str) -> None:
    """ESC 2 goes NaN at 15 s: UNKNOWN from 15 s with the reason, and the summary says when the
    last state was judged and why judgement stopped (not "healthy at t = 14.9 s" alone)."""
    log = mutate(
        FAULT_LOG,
        tmp_path / "esc2nan.bin",
        "ESC",
        esc(lambda t, i, r: math.nan if i == 1 and t >= 15.0 else r),
    )
    d, lines, text, rc = replay(log, models_dir, tmp_path, speed)
    assert rc == 0, text
    assert_unknown_from(lines, 15.05, "rotor 2 ESC rpm not finite")
    assert d.summary.last is not None and d.summary.last.t_s < 15.05
    assert "last judged state at t = 14.9 s; not judged after it" in text, text
    assert "rotor 2 ESC rpm not finite" in text.split("verdict:")[1], text


def test_both_paths_give_the_same_reasons(models_dir: Path, tmp_path: Path) -> None:
    """The input checks see the same samples in the same order in both paths: where both paths
    evaluate the same time, an implausible-input reason is the same."""
    log = mutate(
        HEALTHY_LOG,
        tmp_path / "mixed.bin",
        "ESC",
        esc(lambda t, i, r: 0.0 if i == 4 and 15.0 <= t < 16.5 else r),
    )
    _, batch, _, _ = replay(log, models_dir, tmp_path, "max")
    _, stream, _, _ = replay(log, models_dir, tmp_path, "2000")
    b = {round(float(x["t_s"]), 3): x["reason"] for x in batch}  # type: ignore[arg-type]
    s = {round(float(x["t_s"]), 3): x["reason"] for x in stream}  # type: ignore[arg-type]
    common = sorted(set(b) & set(s))
    assert len(common) > 100
    implausible = [t for t in common if str(b[t]).startswith("implausible")]
    assert implausible, "the stopped ESC was not seen"
    assert all(b[t] == s[t] for t in implausible)
    assert all(str(s[t]).startswith("implausible") for t in common if str(b[t]).startswith("impl"))
    assert min(implausible) == pytest.approx(15.5, abs=0.15)
    assert max(implausible) >= 16.5 + 9.0  # held one window span after the ESC recovers


def test_cli_replay_that_judged_nothing_exits_3(tmp_path: Path) -> None:
    models = tmp_path / "m"
    models.mkdir()
    make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm")
    log = mutate(HEALTHY_LOG, tmp_path / "dead.bin", "ESC", esc(lambda t, i, r: r * 4.0))
    p = start_monitor(
        ["--connect", str(log), "--speed", "max"],
        env={"FDI_MODEL_MODELS_DIR": str(models)},
    )
    out, err = p.communicate(timeout=60)
    assert p.returncode == EXIT_NOTHING_JUDGED, err
    assert "replay judged no state" in err and "outside the model's range" in err
    assert "judgement: no state judged" in out
