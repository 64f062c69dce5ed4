"""Several damaged rotors (``monitor.model.several``): the gate between the vehicle's model and
the model for several damaged rotors, the card that marks such a model, the picker that keeps it
out of the vehicle's model's place, and the daemon's published series (batch and streaming) as
``fdi-train evaluate`` scores it."""

from __future__ import annotations

import asyncio
import io
import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from daemon_helpers import ROOT
from prometheus_client import CollectorRegistry

from monitor.daemon.config import cli_overrides, load_config
from monitor.daemon.live import Daemon
from monitor.daemon.sdnotify import Notifier
from monitor.errors import ModelError
from monitor.model.infer import ModelMeta, ShippedModels, find_model, read_metadata
from monitor.model.several import SeveralGate, gate_series
from monitor.pipeline.frames import frame_by_name
from training.fixtures import make_test_model
from training.onnx_meta import write_card

FAULT_LOG = ROOT / "tests" / "fixtures" / "daemon" / "hover_r4_tip15_at15s.bin"
HEXA = frame_by_name("hexa-x")


def _several(path: Path, bias: float, level: float = 0.04) -> Path:
    make_test_model(path, rotor_channel="rpm", bias=bias)
    write_card(path, several_rotors={"level": level, "chosen_on": "a test"})
    return path


def test_the_gate_opens_on_two_rotors_at_the_level() -> None:
    g = SeveralGate(0.04, 0.0)  # no averaging: each state as it comes
    own = tuple(np.full(6, v) for v in (0.01, 0.0, 0.02))
    one = (np.array([0.1, 0.01, 0, 0, 0, 0]),) * 3
    two = (np.array([0.1, 0.04, 0, 0, 0, 0]),) * 3
    assert g.choose(0.0, own, one) is own and not g.open  # one rotor: the vehicle's model
    s, _, _ = g.choose(0.1, own, two)
    assert g.open and g.judged == 1 and s[1] == pytest.approx(0.04)
    assert g.choose(0.2, own, one) is own and g.judged == 1


def test_the_gate_reads_the_average() -> None:
    """A single window with two rotors high does not open a 1 s average that stays below."""
    g = SeveralGate(0.04, 1.0)
    own = tuple(np.zeros(6) for _ in range(3))
    low, spike = np.zeros(6), np.array([0.2, 0.2, 0, 0, 0, 0])
    for k in range(9):
        g.choose(k * 0.1, own, (low, low, low))
    g.choose(0.9, own, (spike, spike, spike))  # averaged: 0.02 each
    assert not g.open


def test_gate_series_is_the_streaming_gate() -> None:
    rng = np.random.default_rng(3)
    t = np.arange(200) * 0.1
    own = tuple(rng.uniform(0, 0.1, (200, 6)) for _ in range(3))
    several = tuple(rng.uniform(0, 0.08, (200, 6)) for _ in range(3))
    got = gate_series(0.04, 1.0, t, own, several)
    g = SeveralGate(0.04, 1.0)
    for i in range(200):
        want = g.choose(t[i], tuple(a[i] for a in own), tuple(a[i] for a in several))
        for a, b in zip(got, want, strict=True):
            np.testing.assert_allclose(a[i], b, atol=1e-6)
    assert 0 < g.judged < 200
    with pytest.raises(ValueError, match="must be"):
        gate_series(0.04, 1.0, t[:10], own, several)


def test_the_card_marks_a_model_for_several_rotors(tmp_path: Path) -> None:
    p = _several(tmp_path / "hexa-x-rpm-several.onnx", 0.0)
    meta = read_metadata(p)
    assert meta.several_level == 0.04 and meta.role == "several"
    assert "several_rotors" in json.loads(p.with_suffix(".json").read_text())
    plain = read_metadata(make_test_model(tmp_path / "m.onnx"))
    assert plain.role == "" and plain.several_level is None
    assert "several_rotors" not in plain.to_dict()  # written only where there is one
    for bad in ({"level": 0.0}, {"level": 1.5}, {"chosen_on": "no level"}):
        with pytest.raises(ModelError, match="several_rotors.level"):
            ModelMeta.from_dict(replace(meta, several_rotors=bad).to_dict())
    after = replace(meta, training={"config": {"calibrate_flights": True}})
    with pytest.raises(ModelError, match="not windows calibrated by the in-flight baseline"):
        ModelMeta.from_dict(after.to_dict())


def test_the_picker_keeps_each_model_in_its_role(tmp_path: Path) -> None:
    d = tmp_path / "models"
    d.mkdir()
    own = make_test_model(d / "hexa-x-rpm.onnx")
    several = _several(d / "hexa-x-rpm-zz-several.onnx", 0.0)  # sorts last: never the model
    assert find_model(d, "hexa-x", "rpm") == own
    assert find_model(d, "hexa-x", "rpm", role="several") == several
    for preload in (False, True):
        pick = ShippedModels("", str(d))
        if preload:
            pick.preload()
        assert pick(HEXA, "rpm").path == own
        found = pick.several(HEXA, "rpm")
        assert found is not None and found.path == several
        assert pick.several(HEXA, "pwm") is None  # none for motor outputs
    assert ShippedModels("", str(d), several_path="off").several(HEXA, "rpm") is None
    assert ShippedModels(str(own), str(d)).several(HEXA, "rpm") is None  # a model of one's own
    given = ShippedModels(str(own), str(d), several_path=str(several)).several(HEXA, "rpm")
    assert given is not None and given.path == several


def _replay(models: Path, tmp_path: Path, **cli: str) -> tuple[Daemon, dict[float, list[float]]]:
    out = tmp_path / "out.jsonl"
    pairs = {"link.url": str(FAULT_LOG), "model.models_dir": str(models), "output.jsonl": str(out)}
    cfg = load_config(None, environ={}, cli=cli_overrides(pairs | cli))
    d = Daemon(cfg, registry=CollectorRegistry(), notifier=Notifier(None), stdout=io.StringIO())
    assert asyncio.run(d.run()) == 0
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    return d, {round(float(ln["t_s"]), 3): ln["severity"] for ln in lines if ln["severity"]}


@pytest.mark.parametrize("speed", ["max", "1000"], ids=["batch", "streaming"])
def test_replay_publishes_what_evaluate_scores_with_the_gate(tmp_path: Path, speed: str) -> None:
    """With a model for several rotors beside the vehicle's, the daemon publishes, state by
    state, what ``fdi-train evaluate``'s judge scores (``training.evaluate.published_series``);
    the gate opens where the several-rotor model reads two rotors at its level (here after the
    fault, whose rotor and its neighbours read high), and ``model.several_path: off`` publishes
    the vehicle's model alone."""
    from monitor.decision import DecisionConfig, smooth_series
    from monitor.model.baseline import BaselineConfig
    from monitor.model.infer import Model
    from monitor.pipeline.window import log_windows
    from training.evaluate import InFlightTally, Selection, make_judge, published_series

    models = tmp_path / "models"
    models.mkdir()
    own = make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    _several(models / "hexa-x-rpm-several.onnx", bias=0.03, level=0.06)
    d, published = _replay(models, tmp_path, **{"replay.speed": speed})
    assert d.engine.several is not None
    assert d.registry.get_sample_value("fdi_several_rotors_state") in (0.0, 1.0)
    judged = d.engine.several.judged
    model = Model.load(own)
    sel = Selection([], "flight", False, {})
    j = make_judge(own, model, sel, None, None, DecisionConfig(), 1, BaselineConfig(), None, "auto")
    assert j.several is not None
    tl, w = log_windows(FAULT_LOG, j.cfg)
    t = np.asarray(w.t_end_s, np.float64)
    sev = published_series(j, "fixture", tl, w.x, t, None, InFlightTally())[0][0]
    assert len(published) == len(t) > 100
    for k in range(len(t)):
        np.testing.assert_allclose(published[round(float(t[k]), 3)], sev[k], atol=2e-5)
    assert 0 < judged < len(t)  # the gate opened on part of the flight only
    off, alone = _replay(models, tmp_path, **{"replay.speed": speed, "model.several_path": "off"})
    assert off.registry.get_sample_value("fdi_several_rotors_state") == -1.0
    plain = smooth_series(DecisionConfig().smooth_s, t, model.predict(w.x).severity)[0]
    for k in range(len(t)):
        np.testing.assert_allclose(alone[round(float(t[k]), 3)], plain[k], atol=2e-5)
    assert int((np.abs(plain - sev) > 1e-4).any(axis=1).sum()) == judged


@pytest.mark.parametrize("speed", ["max", "1000"], ids=["batch", "streaming"])
def test_the_several_rotor_model_reads_the_flight_baseline_beside_an_rpm_model(
    tmp_path: Path, speed: str
) -> None:
    """An ESC-RPM vehicle with the in-flight baseline on and no model for after it: once the
    flight's baseline is learnt, the several-rotor model reads the windows with it, as the
    vehicle's model does; the daemon (batch and streaming) publishes what ``fdi-train evaluate``
    scores, and that differs from the several-rotor model read with the vehicle's calibration."""
    from monitor.decision import DecisionConfig
    from monitor.model.baseline import BaselineConfig, InFlightBaseline
    from monitor.model.infer import Model
    from monitor.pipeline.window import log_windows
    from training.evaluate import InFlightTally, Selection, _gated, make_judge, published_series

    models = tmp_path / "models"
    models.mkdir()
    own = make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    _several(models / "hexa-x-rpm-several.onnx", bias=0.03, level=0.06)
    d, published = _replay(
        models, tmp_path, **{"replay.speed": speed, "in_flight_baseline.enabled": "true"}
    )
    assert d.engine.baseline is not None and d.engine.after_model is None
    assert d.engine.baseline.flights == 1  # learnt in this flight
    model = Model.load(own)
    sel = Selection([], "flight", False, {})
    ifb = BaselineConfig(enabled=True)
    j = make_judge(own, model, sel, None, None, DecisionConfig(), 1, ifb, None, "auto")
    assert j.several is not None and j.after is None and j.ifb is not None
    tl, w = log_windows(FAULT_LOG, j.cfg)
    t = np.asarray(w.t_end_s, np.float64)
    (sev, _, _), bl = published_series(j, "fixture", tl, w.x, t, None, InFlightTally())
    assert isinstance(bl, InFlightBaseline) and bl.ready_t_s is not None
    assert len(published) == len(t) > 100
    for k in range(len(t)):
        np.testing.assert_allclose(published[round(float(t[k]), 3)], sev[k], atol=2e-5)
    # the same flight with the several-rotor model on the vehicle's calibration alone
    from monitor.model.baseline import flight_published

    own_series = flight_published(model, w.x, t, j.decision.smooth_s, None, bl, None)
    uncal = _gated(j, w.x, t, None, own_series, [slice(0, len(t))])[0]
    after = t > bl.ready_t_s
    assert np.abs(uncal[after] - sev[after]).max() > 1e-3
    np.testing.assert_allclose(uncal[~after], sev[~after], atol=2e-5)
