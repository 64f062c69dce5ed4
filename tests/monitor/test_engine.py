"""``monitor.daemon.engine.Engine`` directly: what it keeps stays bounded in a long-running daemon."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import monitor.daemon.engine as engine_mod
from monitor.daemon.engine import Engine, Evaluation
from monitor.decision import DecisionConfig
from monitor.errors import ModelError
from monitor.model.infer import Model, ShippedModels
from monitor.pipeline.frames import FRAMES
from training.fixtures import make_test_model


def test_engine_stats_stay_bounded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(engine_mod, "STATS_KEEP", 5)
    model = Model.load(make_test_model(tmp_path / "hexa-x-rpm.onnx"))
    got: list[Evaluation] = []
    eng = Engine(DecisionConfig(), lambda frame, channel: model, got.append, live_detect=False)
    eng.configure(FRAMES["hexa-x"], "rpm")
    assert eng.model is model and eng.model_order is None
    win = np.zeros((model.meta.window, len(model.meta.feature_names)), dtype=np.float32)
    for k in range(40):
        eng.push_window(0.1 * (k + 1), win)
    assert len(got) == 40 and all(ev.severity is not None for ev in got)
    assert eng.stats.valid == 40
    assert len(eng.stats.inference_s) == 5  # the latest only, not one per state forever


def test_preloaded_models_are_picked_without_reading_files(tmp_path: Path) -> None:
    d = tmp_path / "models"
    d.mkdir()
    make_test_model(d / "hexa-x-rpm.onnx", rotor_channel="rpm")
    make_test_model(d / "hexa-x-pwm.onnx", rotor_channel="pwm")
    picker = ShippedModels("", str(d))
    assert picker.preload() == 2
    d.rename(tmp_path / "gone")  # what the daemon picks later on its event loop is in memory
    assert picker(FRAMES["hexa-x"], "pwm").meta.rotor_channel == "pwm"
    assert picker(FRAMES["hexa-x"], "rpm").meta.rotor_channel == "rpm"
    with pytest.raises(ModelError, match="no model"):
        picker(FRAMES["hexa-plus"], "rpm")


def test_engines_sharing_one_model_keep_their_own_calibration(tmp_path: Path) -> None:
    """``ShippedModels`` caches one ``Model`` per file; two vehicles' engines on it must each
    apply their own airframe baseline, not whichever engine was configured last."""
    from monitor.model.calibrate import Calibration

    model = Model.load(make_test_model(tmp_path / "hexa-x-rpm.onnx"))
    win = np.zeros((model.meta.window, len(model.meta.feature_names)), dtype=np.float32)
    rotors = model.meta.rotor_index
    win[:, rotors] = 5000.0
    win[:, rotors[4]] = 5100.0  # rotor 5 reads 2 % high on this airframe when healthy
    share = np.ones(6)
    share[4] = 1.02
    cal = Calibration("hexa-x", "rpm", tuple(share * np.exp(-np.mean(np.log(share)))))
    got: dict[str, list[Evaluation]] = {"cal": [], "raw": []}
    engines = {
        name: Engine(
            DecisionConfig(),
            lambda frame, channel: model,
            got[name].append,
            live_detect=False,
            calibration=c,
        )
        for name, c in (("cal", cal), ("raw", None))
    }
    for eng in engines.values():  # both configured before either evaluates
        eng.configure(FRAMES["hexa-x"], "rpm")
    for eng in engines.values():
        eng.push_window(0.1, win)
    assert got["cal"][0].severity is not None and got["raw"][0].severity is not None
    assert max(got["cal"][0].severity) < 1e-3
    assert got["raw"][0].severity[4] > 0.05


def test_engine_publishes_the_average_and_forgets_it_over_a_gap(tmp_path: Path) -> None:
    model = Model.load(make_test_model(tmp_path / "hexa-x-rpm.onnx"))
    got: list[Evaluation] = []
    eng = Engine(
        DecisionConfig(smooth_s=1.0), lambda frame, channel: model, got.append, live_detect=False
    )
    eng.configure(FRAMES["hexa-x"], "rpm")
    healthy = np.zeros((model.meta.window, len(model.meta.feature_names)), dtype=np.float32)
    healthy[:, model.meta.rotor_index] = 5000.0
    damaged = healthy.copy()
    damaged[:, model.meta.rotor_index[2]] = 5100.0  # rotor 3 reads about 8 %
    for k in range(10):
        eng.push_window(0.1 * (k + 1), healthy)
    for k in range(10, 25):
        eng.push_window(0.1 * (k + 1), damaged)
    raw = float(model.predict(damaged[None]).severity[0, 2])
    rotor3 = [ev.severity[2] for ev in got if ev.severity is not None]
    assert rotor3[10] == pytest.approx(raw / 10, rel=1e-5)  # one damaged window of ten
    assert rotor3[19] == pytest.approx(raw, rel=1e-5)  # ten of ten
    eng.push_unknown(2.6, "stale")
    eng.push_window(2.7, healthy)
    assert got[-1].severity is not None and got[-1].severity[2] == 0.0  # nothing carried over


def _states_with_card(model: Model, levels: dict[str, float], decision: DecisionConfig) -> Engine:
    """The engine on 30 s of a vehicle whose rotor 5 spins 2 % fast (about 0.1 severity), with
    ``levels`` on the model's card."""
    from dataclasses import replace

    carded = Model(model.session, replace(model.meta, alert_levels=levels), model.path)
    eng = Engine(decision, lambda frame, channel: carded, lambda ev: None, live_detect=False)
    eng.configure(FRAMES["hexa-x"], "rpm")
    win = np.zeros((model.meta.window, len(model.meta.feature_names)), dtype=np.float32)
    rotors = model.meta.rotor_index
    win[:, rotors] = 5000.0
    win[:, rotors[4]] = 5100.0
    for k in range(300):
        eng.push_window(0.1 * (k + 1), win)
    eng.flush()
    return eng


def test_the_engine_judges_with_the_levels_of_the_model_card(tmp_path: Path) -> None:
    """A card's ``alert_levels`` (chosen on its validation flights) are the daemon's rule: a
    0.1 severity alerts at the default 5 % but not under a card's 15 %, unless the config
    says ``from_model: false``."""
    from monitor.decision import RotorState

    model = Model.load(make_test_model(tmp_path / "hexa-x-rpm.onnx"))
    card = {"warning_severity": 0.15, "smooth_s": 5.0}
    plain = _states_with_card(model, {}, DecisionConfig())
    assert plain.rule.rotor_states[4] == RotorState.SUSPECT
    carded = _states_with_card(model, card, DecisionConfig())
    assert carded.decision_cfg.warning_severity == 0.15 and carded.decision_cfg.smooth_s == 5.0
    assert carded.rule.rotor_states[4] == RotorState.HEALTHY
    assert carded.smoother.smooth_s == 5.0
    kept = _states_with_card(model, card, DecisionConfig(from_model=False))
    assert kept.decision_cfg == DecisionConfig(from_model=False)
    assert kept.rule.rotor_states[4] == RotorState.SUSPECT
    # a new config (SIGHUP) is applied with the card's levels again
    carded.reconfigure(DecisionConfig(warning_min_s=1.0), 1, 1.0)
    assert carded.decision_cfg.warning_severity == 0.15 and carded.decision_cfg.warning_min_s == 1.0


def test_the_models_for_noisy_vehicles_judge_a_noisy_flight_until_it_ends(tmp_path: Path) -> None:
    """A flight whose body rates are noisier than every training flight of the vehicle's model
    is judged by the models for noisy vehicles from the window that shows it; the flight after
    it by the vehicle's own model again, its domain decided afresh."""
    from monitor.model.noise import RATE_FEATURES
    from monitor.pipeline.plausibility import PlausibilityConfig
    from training.onnx_meta import write_card

    own_dir, noisy_dir = tmp_path / "own", tmp_path / "noisy"
    own_dir.mkdir()
    noisy_dir.mkdir()
    own = make_test_model(own_dir / "hexa-x-rpm.onnx", bias=0.01)
    write_card(own, rate_noise={"flight_max": 1.0, "unit": "deg/s"})  # out above 2 deg/s
    make_test_model(noisy_dir / "hexa-x-rpm.onnx", bias=0.02, name="noisy-test")
    got: list[Evaluation] = []
    eng = Engine(
        DecisionConfig(smooth_s=0.0),
        ShippedModels("", str(own_dir)),
        got.append,
        live_detect=False,
        plausibility=PlausibilityConfig(noise_s=1.0),  # 10 windows decide a flight's domain
        noisy_models=ShippedModels("", str(noisy_dir)),
    )
    eng.configure(FRAMES["hexa-x"], "rpm")
    meta = eng.model.meta if eng.model is not None else None
    assert meta is not None and meta.name == "tiny-test"
    rates = [list(meta.feature_names).index(f) for f in RATE_FEATURES]
    rng = np.random.default_rng(1)

    def window(jitter_deg: float) -> np.ndarray:
        w = np.zeros((meta.window, len(meta.feature_names)), np.float32)
        w[:, meta.rotor_index] = 5000.0
        w[:, rates] = np.radians(rng.normal(0.0, jitter_deg, (meta.window, 2)))
        return w

    t = 0.0
    for _ in range(15):
        t += 0.1
        eng.push_window(t, window(6.0))
    eng.flush()
    first = [None if ev.severity is None else round(ev.severity[0], 4) for ev in got]
    assert first == [None] * 9 + [0.02] * 6  # refused alone, then the noisy set's model
    assert eng.noisy and eng.model is not None and eng.model.meta.name == "noisy-test"
    assert "body-rate noise" in got[0].reason
    eng.push_unknown(t + 0.1, "no state (disarmed, rotors stopped or a gap)")
    assert not eng.noisy and eng.model is not None and eng.model.meta.name == "tiny-test"
    got.clear()
    t += 1.0
    for _ in range(12):
        t += 0.1
        eng.push_window(t, window(0.3))
    eng.flush()
    assert [round(ev.severity[0], 4) for ev in got if ev.severity is not None] == [0.01] * 12


@pytest.mark.parametrize("channel", ["pwm", "rpm"])
@pytest.mark.parametrize("calibrated", [False, True], ids=["uncalibrated", "calibrated"])
def test_an_uncalibrated_motor_output_vehicle_is_told_to_calibrate(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, channel: str, calibrated: bool
) -> None:
    """A motor-output model on a vehicle without an airframe calibration logs how to make one;
    an RPM model, or a calibrated vehicle, does not."""
    from monitor.model.calibrate import Calibration

    model = Model.load(make_test_model(tmp_path / f"hexa-x-{channel}.onnx", rotor_channel=channel))
    cal = Calibration("hexa-x", channel, (1.0,) * 6, pwm_min_us=1000.0) if calibrated else None
    eng = Engine(
        DecisionConfig(),
        lambda frame, ch: model,
        lambda ev: None,
        calibration=cal,
        live_detect=False,
    )
    with caplog.at_level("WARNING", logger="monitor.daemon.engine"):
        eng.configure(FRAMES["hexa-x"], channel)  # type: ignore[arg-type]
    told = [r for r in caplog.records if "fdi-monitor calibrate" in r.getMessage()]
    assert bool(told) == (channel == "pwm" and not calibrated)
