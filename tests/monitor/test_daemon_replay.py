"""Replay of recorded logs through the daemon's engine: committed simulator fixtures give the
expected alerts, ``.tlog`` replays like ``.bin``, batching changes nothing, the real logs never
crash and never read healthy outside the model's domain, bad files are one-line errors."""

from __future__ import annotations

import asyncio
import io
import json
import logging
import math
import struct
import time
from pathlib import Path

import pytest
from daemon_helpers import ROOT, FakeVehicle, start_monitor
from prometheus_client import CollectorRegistry

from monitor.daemon.config import MonitorConfig, cli_overrides, load_config
from monitor.daemon.live import Daemon
from monitor.daemon.replay import EXIT_NOTHING_JUDGED
from monitor.daemon.sdnotify import Notifier
from training.fixtures import make_test_model

FIXTURES = ROOT / "tests" / "fixtures" / "daemon"
FAULT_LOG = FIXTURES / "hover_r4_tip15_at15s.bin"
HEALTHY_LOG = FIXTURES / "hover_healthy.bin"
MODELS = ROOT / "models"


@pytest.fixture(scope="module")
def models_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Stand-ins for the shipped hexa-X models (rpm and pwm), biased so a healthy simulated
    airframe reads below 3 %."""
    d = tmp_path_factory.mktemp("models")
    make_test_model(d / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    make_test_model(d / "hexa-x-pwm.onnx", rotor_channel="pwm", bias=-0.03)
    return d


def _replay(
    source: Path, models_dir: Path, tmp_path: Path, **cli: str
) -> tuple[Daemon, list[dict[str, object]], str]:
    out = tmp_path / f"{source.stem}.jsonl"
    pairs = {"link.url": str(source), "model.models_dir": str(models_dir), "output.jsonl": str(out)}
    pairs.update(cli)
    cfg: MonitorConfig = load_config(None, environ={}, cli=cli_overrides(pairs))
    stdout = io.StringIO()
    d = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=stdout)
    rc = asyncio.run(d.run())
    assert rc == (0 if d.summary.valid else EXIT_NOTHING_JUDGED)  # judged nothing: exit 3
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    return d, lines, stdout.getvalue()


def test_fault_fixture_alerts_the_damaged_rotor_only(models_dir: Path, tmp_path: Path) -> None:
    label = json.loads(FAULT_LOG.with_suffix(".json").read_text())
    fault = label["faults"][0]
    d, lines, text = _replay(FAULT_LOG, models_dir, tmp_path)
    alerts = d.summary.alerts
    assert alerts, text
    assert {a.rotor for a in alerts} == {fault["rotor"]}
    delay = alerts[0].t_s - fault["onset_s"]
    assert 0.0 < delay <= 5.0, text
    # one JSON line per evaluated state, in log time, with the documented keys
    assert len(lines) == d.summary.evaluations
    assert all(a["t_s"] <= b["t_s"] for a, b in zip(lines, lines[1:], strict=False))
    ok = [x for x in lines if x["monitor_state"] != "UNKNOWN"]
    assert ok and all(len(x["severity"]) == 6 and len(x["interval"]) == 6 for x in ok)  # type: ignore[arg-type]
    lo_hi = ok[-1]["interval"][3]  # type: ignore[index]
    assert lo_hi[0] <= ok[-1]["severity"][3] <= lo_hi[1]  # type: ignore[index]
    # before take-off and while the window fills: UNKNOWN, never healthy
    assert lines[0]["monitor_state"] == "UNKNOWN"
    assert "HEALTHY" not in lines[0]["rotor_states"]  # type: ignore[operator]
    # the human summary
    assert f"rotor {fault['rotor']}  warning" in text or f"rotor {fault['rotor']}  critical" in text
    assert "peak severity per rotor" in text
    assert "verdict: rotor 4 damaged" in text


def test_healthy_fixture_raises_no_alert(models_dir: Path, tmp_path: Path) -> None:
    d, lines, text = _replay(HEALTHY_LOG, models_dir, tmp_path)
    assert d.summary.alerts == []
    assert "alerts: none" in text
    assert "verdict: all 6 rotors healthy" in text
    assert any(x["monitor_state"] == "HEALTHY" for x in lines)
    # on the ground, disarmed, before take-off: UNKNOWN (never healthy), NaN-free nulls
    ground = [x for x in lines if str(x["reason"]).startswith("no state")]
    assert ground and ground[0]["t_s"] == 0.0
    assert all(x["monitor_state"] == "UNKNOWN" and x["severity"] is None for x in ground)
    assert all(s == "UNKNOWN" for x in ground for s in x["rotor_states"])  # type: ignore[attr-defined]
    first_valid = next(x["t_s"] for x in lines if x["severity"] is not None)
    assert all(x["monitor_state"] == "UNKNOWN" for x in lines if x["t_s"] < first_valid)


def test_batched_replay_equals_one_by_one(models_dir: Path, tmp_path: Path) -> None:
    _, fast, _ = _replay(FAULT_LOG, models_dir, tmp_path / "a" if _mk(tmp_path / "a") else tmp_path)
    _, paced, _ = _replay(FAULT_LOG, models_dir, _mk(tmp_path / "b"), **{"replay.speed": "1000"})
    assert len(fast) == len(paced)
    for a, b in zip(fast, paced, strict=True):
        assert a["t_s"] == b["t_s"] and a["rotor_states"] == b["rotor_states"]
        if a["severity"] is not None:
            assert b["severity"] == pytest.approx(a["severity"], abs=3e-5)


def _mk(p: Path) -> Path:
    p.mkdir(exist_ok=True)
    return p


def test_speed_paces_replay_in_real_time(models_dir: Path, tmp_path: Path) -> None:
    t0 = time.perf_counter()
    d, _, _ = _replay(HEALTHY_LOG, models_dir, tmp_path, **{"replay.speed": "40"})
    wall = time.perf_counter() - t0
    assert d.summary.duration_s / 40.0 * 0.9 <= wall <= d.summary.duration_s / 40.0 + 3.0


def _write_tlog(path: Path, rotor: int, onset_s: float) -> None:
    """MAVProxy's .tlog format: 8-byte big-endian microseconds, then the raw MAVLink frame."""
    v = FakeVehicle(1, fault_rotor=rotor, fault_onset_s=onset_s)
    with path.open("wb") as f:
        for k in range(400):
            t = k * 0.1 + 0.003
            for m in v._messages(k, t):
                f.write(struct.pack(">Q", int((1.7e9 + t) * 1e6)) + m.pack(v.mav))
    v.sock.close()


def test_tlog_replay(models_dir: Path, tmp_path: Path) -> None:
    tlog = tmp_path / "flight.tlog"
    _write_tlog(tlog, rotor=2, onset_s=15.0)
    d, lines, text = _replay(tlog, models_dir, tmp_path)
    assert {a.rotor for a in d.summary.alerts} == {2}, text
    assert lines[-1]["rotor_states"][1] in ("SUSPECT", "FAULT")  # type: ignore[index]


def test_real_logs_never_crash_and_never_read_healthy_out_of_domain(
    real_logs_dir: Path, tmp_path: Path
) -> None:
    """The hexa logs (the quads are judged by models/quad-x-pwm.onnx:
    tests/training/test_realflights.py). The hexa-plus is outside the models' domain: UNKNOWN
    throughout. The two HEXA CW_X logs have the geometry of hexa-X (served through the explicit
    permutation by motor position of tests/monitor/test_frame_permutation.py) until their failed
    motors are taken from the autopilot at 17.0 s (SERVOn_FUNCTION = 1, passthrough): the healthy
    flight before is judged, and from then on those rotors are not driven by the mixer, which no
    model was trained on, so the monitor says UNKNOWN with that reason. Every log: no alert, no
    crash."""
    models = MODELS if (MODELS / "hexa-x-rpm.onnx").exists() else None
    for log in sorted(real_logs_dir.glob("hexa*.bin")):
        d, lines, text = _replay(log, models or _stand_in(tmp_path), _mk(tmp_path / log.stem))
        assert lines, log.name
        assert d.summary.alerts == [], f"{log.name}: {text}"
        if log.name.startswith("hexax_"):
            judged = [x for x in lines if x["monitor_state"] != "UNKNOWN"]
            after = [x for x in lines if float(x["t_s"]) >= 17.1]  # type: ignore[arg-type]
            assert judged and all(float(x["t_s"]) < 17.1 for x in judged), text  # type: ignore[arg-type]
            assert after and all(
                "on no output channel (SERVOn_FUNCTION) from 1" in str(x["reason"]) for x in after
            ), text
            continue
        assert all(x["monitor_state"] == "UNKNOWN" for x in lines), log.name
        assert all(str(x["reason"]).startswith("out of domain") for x in lines), log.name
        assert all(s == "UNKNOWN" for x in lines for s in x["rotor_states"]), log.name  # type: ignore[attr-defined]
        assert "monitor UNKNOWN throughout: out of domain" in text


def _stand_in(tmp_path: Path) -> Path:
    d = tmp_path / "stand-in-models"
    if not d.exists():
        d.mkdir()
        make_test_model(d / "hexa-x-rpm.onnx", rotor_channel="rpm")
        make_test_model(d / "hexa-x-pwm.onnx", rotor_channel="pwm")
    return d


@pytest.mark.parametrize(
    ("content", "name"),
    [(b"", "empty.bin"), (bytes(range(256)) * 20, "random.bin"), (b"hello\n", "text.tlog")],
)
def test_bad_log_files_are_one_line_errors(tmp_path: Path, content: bytes, name: str) -> None:
    f = tmp_path / name
    f.write_bytes(content)
    p = start_monitor(["--connect", str(f), "--model", str(tmp_path / "none.onnx")])
    _, err = p.communicate(timeout=30)
    assert p.returncode == 2, err
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1].startswith("fdi-monitor: error:")


def test_cli_replay_prints_summary(models_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "cli.jsonl"
    p = start_monitor(
        ["--connect", str(FAULT_LOG), "--output", str(out), "--speed", "max"],
        env={"FDI_MODEL_MODELS_DIR": str(models_dir)},
    )
    stdout, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    assert "alerts (" in stdout and "rotor 4" in stdout
    first = json.loads(out.read_text().splitlines()[0])
    assert set(first) >= {"t_s", "severity", "interval", "rotor_states", "monitor_state"}
    assert not math.isnan(first["t_s"])


def test_calibration_removes_the_airframe_baseline(tmp_path: Path) -> None:
    """The unbiased tiny model reads the reference airframe's own rotor spread as damage on
    rotor 1; ``--calibration`` from a healthy flight (``fdi-monitor calibrate``) removes it."""
    models = _mk(tmp_path / "m")
    make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm")
    cal = tmp_path / "airframe.yaml"
    p = start_monitor(["calibrate", str(HEALTHY_LOG), "--out", str(cal)])
    _, err = p.communicate(timeout=60)
    assert p.returncode == 0, err
    plain, _, _ = _replay(FAULT_LOG, models, _mk(tmp_path / "plain"))
    calibrated, _, text = _replay(
        FAULT_LOG, models, _mk(tmp_path / "cal"), **{"model.calibration": str(cal)}
    )
    assert 1 in {a.rotor for a in plain.summary.alerts}  # the uncalibrated false alarm
    assert {a.rotor for a in calibrated.summary.alerts} == {4}, text


@pytest.mark.parametrize(("log", "rotors"), [(FAULT_LOG, {4}), (HEALTHY_LOG, set())])
def test_shipped_model_on_the_fixtures(log: Path, rotors: set[int], tmp_path: Path) -> None:
    """With the daemon's default model choice (the shipped models/): the expected alerts."""
    if not (MODELS / "hexa-x-rpm.onnx").exists():
        pytest.skip("models/hexa-x-rpm.onnx is not shipped yet (issue 4)")
    d, _, text = _replay(log, MODELS, tmp_path)
    assert "hexa-x-rpm.onnx" in d.summary.model
    assert {a.rotor for a in d.summary.alerts} == rotors, text
    if rotors:
        onset = json.loads(log.with_suffix(".json").read_text())["faults"][0]["onset_s"]
        assert d.summary.alerts[0].t_s - onset <= 5.0, text


def test_replay_publishes_what_evaluate_scores(models_dir: Path, tmp_path: Path) -> None:
    """The daemon's published severity (the 1 s average) is the series ``fdi-train evaluate``
    scores: the batch windows, the model, ``monitor.decision.smooth_series``."""
    import numpy as np

    from monitor.decision import DecisionConfig, smooth_series
    from monitor.model.infer import Model
    from monitor.pipeline.window import log_windows
    from training.dataset import pipeline_cfg

    d, lines, _ = _replay(FAULT_LOG, models_dir, tmp_path)
    assert d.registry.get_sample_value("fdi_in_flight_baseline_state") == -1.0  # off
    published = {round(float(ln["t_s"]), 3): ln["severity"] for ln in lines if ln["severity"]}
    model = Model.load(models_dir / "hexa-x-rpm.onnx")
    _, w = log_windows(FAULT_LOG, pipeline_cfg(10.0, 100, 1, "auto"))
    t = np.asarray(w.t_end_s, np.float64)
    sev = smooth_series(DecisionConfig().smooth_s, t, model.predict(w.x).severity)[0]
    assert len(published) == len(t) > 100
    for k in range(len(t)):
        np.testing.assert_allclose(published[round(float(t[k]), 3)], sev[k], atol=2e-5)
    raw = model.predict(w.x).severity
    assert np.abs(raw - sev).max() > 1e-3  # the average is not a no-op on this flight


@pytest.mark.parametrize("speed", ["max", "1000"], ids=["batch", "streaming"])
def test_replay_with_in_flight_baseline_publishes_what_evaluate_scores(
    models_dir: Path, tmp_path: Path, speed: str
) -> None:
    """``in_flight_baseline.enabled``: the daemon's published severity, through the batch path
    (``--speed max``, batched model calls) and the streaming path (sample by sample), is the
    series ``fdi-train evaluate --in-flight-baseline`` scores (``monitor.model.baseline.flight_published``
    on the batch windows), and the baseline is learnt before the fault (at 15 s)."""
    import numpy as np

    from monitor.decision import DecisionConfig
    from monitor.model.baseline import BaselineConfig, InFlightBaseline, flight_published
    from monitor.model.infer import Model
    from monitor.pipeline.window import log_windows
    from training.dataset import pipeline_cfg

    d, lines, _ = _replay(
        FAULT_LOG,
        models_dir,
        tmp_path,
        **{"in_flight_baseline.enabled": "true", "replay.speed": speed},
    )
    bl = d.engine.baseline
    assert bl is not None and bl.state == "ready" and bl.ready_t_s is not None
    assert bl.ready_t_s < 15.0
    assert d.registry.get_sample_value("fdi_in_flight_baseline_state") == 1.0  # learnt
    published = {round(float(ln["t_s"]), 3): ln["severity"] for ln in lines if ln["severity"]}
    model = Model.load(models_dir / "hexa-x-rpm.onnx")
    tl, w = log_windows(FAULT_LOG, pipeline_cfg(10.0, 100, 1, "auto"))
    t = np.asarray(w.t_end_s, np.float64)
    m = model.meta
    ref = InFlightBaseline(
        BaselineConfig(enabled=True),
        m.frame,
        m.rotor_channel,
        list(tl.feature_names),
        m.rotor_index,
        m.rate_hz,
    )
    sev = flight_published(model, w.x, t, DecisionConfig().smooth_s, None, ref)[0]
    assert ref.ready_t_s == pytest.approx(bl.ready_t_s)
    assert len(published) == len(t) > 100
    for k in range(len(t)):
        np.testing.assert_allclose(published[round(float(t[k]), 3)], sev[k], atol=2e-5)
    assert {a.rotor for a in d.summary.alerts} == {4}


def test_shipped_motor_output_pair_on_the_fixtures(tmp_path: Path) -> None:
    """The shipped motor-output model as the daemon runs it by default (the in-flight baseline
    on, then ``models/hexa-x-pwm-inflight.onnx``), scored by ``fdi-train evaluate`` on the
    fixtures' motor outputs: both flights learn the baseline, rotor 4 is named, no false alarm."""
    if not (MODELS / "hexa-x-pwm-inflight.onnx").exists():
        pytest.skip("models/hexa-x-pwm-inflight.onnx is not shipped")
    from training.evaluate import evaluate

    m = evaluate(MODELS / "hexa-x-pwm.onnx", FIXTURES, tmp_path, plots=False, threads=1)
    d = json.loads((tmp_path / "details.json").read_text())
    b = d["in_flight_baseline"]
    assert b["after_model"].endswith("hexa-x-pwm-inflight.onnx") and b["flights_learnt"] == 2
    assert d["detections"] == 1 and not d["missed"] and d["false_alarms"] == 0
    assert not d["wrong_rotor_alerts"] and m["isolation_acc"] == 100.0


def test_a_motor_output_model_given_reads_the_motor_outputs_of_an_esc_vehicle(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    """``--model`` a motor-output model on a log with ESC rpm: the daemon reads the log's motor
    outputs (the model's channel), not ESC rpm that the model cannot judge (UNKNOWN throughout)."""
    model = make_test_model(tmp_path / "mine-pwm.onnx", rotor_channel="pwm")
    caplog.set_level(logging.INFO, logger="monitor.daemon.replay")
    d, lines, text = _replay(
        FAULT_LOG, _mk(tmp_path / "none"), tmp_path, **{"model.path": str(model)}
    )
    assert d.summary.valid > 0, text
    assert "motor outputs read" in caplog.text
    judged = [x for x in lines if x["monitor_state"] != "UNKNOWN"]
    assert judged and all(x["severity"] is not None for x in judged)
    assert "the model needs 'pwm'" not in text
