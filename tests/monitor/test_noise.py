"""The noise gate (monitor.model.noise): a window noisier than the model's training flights is
out of its domain, and so is a flight whose body rates are noisier than any training flight's.
The statistics ignore what moves every rotor together and a manoeuvre's steady turn, the card
carries them through a save and a load, and a replay says UNKNOWN with the reason where the
card's domain is exceeded (judging again with the gate off), or hands the flight to the models
for noisy vehicles where it has them, and gives the next flight back to the vehicle's own."""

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
from monitor.model.infer import ModelMeta, read_metadata
from monitor.model.noise import (
    NoiseDomain,
    NoiseGate,
    domain_windows,
    rate_noise,
    step_noise,
)
from training.fixtures import make_test_model, tiny_meta
from training.onnx_meta import write_card

FAULT_LOG = ROOT / "tests" / "fixtures" / "daemon" / "hover_r4_tip15_at15s.bin"
ROTORS = list(range(12, 18))  # tiny_meta's rotor columns
RATES = [9, 10]  # tiny_meta's roll and pitch rate columns (p, q)


def _windows(jitter: float, collective: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    x = np.zeros((3, 100, 18), np.float32)
    x[:, :, ROTORS] = 1500.0 + rng.normal(0.0, jitter, (3, 100, 6))
    x[:, :, ROTORS] += (collective * np.sin(np.arange(100) / 3.0))[None, :, None]
    return x


def test_step_noise_reads_the_jitter_between_rotors_not_the_collective() -> None:
    quiet = step_noise(_windows(1.0, 0.0), ROTORS)
    noisy = step_noise(_windows(20.0, 0.0), ROTORS)
    climbing = step_noise(_windows(1.0, 200.0), ROTORS)
    assert quiet.shape == (3,)
    assert np.all(noisy > 10 * quiet)
    # every rotor moving together by up to 67 us a state: no noise between the rotors
    assert np.allclose(climbing, quiet, rtol=0.05)
    assert step_noise(_windows(20.0, 0.0)[0], ROTORS).shape == (1,)
    with pytest.raises(ValueError):
        step_noise(np.zeros((100,)), ROTORS)


def _shaken(jitter_deg: float, turn_deg: float = 0.0, seed: int = 0) -> np.ndarray:
    """Three windows whose roll and pitch rates jitter by ``jitter_deg`` deg/s, on a steady
    turn of ``turn_deg`` deg/s per state."""
    rng = np.random.default_rng(seed)
    x = np.zeros((3, 100, 18), np.float32)
    x[:, :, ROTORS] = 1500.0
    steady = np.radians(turn_deg) * np.arange(100)[None, :, None]
    x[:, :, RATES] = steady + np.radians(rng.normal(0.0, jitter_deg, (3, 100, 2)))
    return x


def test_rate_noise_reads_the_jitter_of_the_rates_not_a_steady_turn() -> None:
    quiet = rate_noise(_shaken(0.3), RATES)
    shaken = rate_noise(_shaken(4.0), RATES)
    turning = rate_noise(_shaken(0.3, turn_deg=0.05), RATES)
    assert quiet.shape == (3,) and np.all(shaken > 8 * quiet)
    assert np.allclose(turning, quiet, rtol=0.3)  # 0.05 deg/s more each state: a smooth turn
    assert 3.0 < float(np.median(shaken)) < 6.5  # deg/s: the median step of N(0, 4) is 2.7 x 1.35
    with pytest.raises(ValueError):
        rate_noise(np.zeros((100,)), RATES)


def _rate_gate(flight_max: float = 1.0) -> NoiseGate:
    meta = replace(tiny_meta(rotor_channel="pwm"), rate_noise={"flight_max": flight_max})
    gate = NoiseGate.for_model(meta, 2.0)
    assert gate is not None and gate.rates is not None
    return gate


def test_a_flight_whose_rates_are_noisier_than_every_training_flight_leaves_the_domain() -> None:
    gate = _rate_gate(1.0)  # limit 2 deg/s; no rotor-channel limit on this card
    assert (
        gate.rates is not None
        and gate.rates.limit == 2.0
        and gate.reason(_windows(50.0, 0.0)[0]) == ""
    )
    quiet, shaken = _shaken(0.5)[0], _shaken(6.0)[0]
    dom = NoiseDomain(gate, hold_s=1.0, period_s=0.1)  # its median decides from the 10th window
    assert "this window's" in dom.reason(shaken)  # the flight not known yet: refused alone
    assert dom.reason(quiet) == ""
    for _ in range(7):
        assert dom.reason(shaken) and not dom.latched
    why = dom.reason(shaken)  # 10 windows, 9 of them shaken: the flight's median is
    assert (
        dom.latched and "median of this flight's windows" in why and "until the flight ends" in why
    )
    assert dom.reason(quiet) == why
    dom.reset()
    for _ in range(9):
        dom.reason(quiet)
    assert dom.reason(shaken) == ""  # a quiet flight's shaken window (a gust, a damaged rotor)
    assert dom.reason(shaken) == "" and not dom.latched
    assert NoiseGate.for_model(replace(tiny_meta(), rate_noise={"flight_max": 1.0}), 0.0) is None


def test_the_gate_refuses_only_windows_above_its_margin() -> None:
    meta = replace(tiny_meta(rotor_channel="pwm"), rotor_noise={"max": 2.0, "unit": "us"})
    gate = NoiseGate.for_model(meta, 2.0)
    assert gate is not None and gate.limit == 4.0
    assert gate.reason(_windows(1.0, 0.0)[0]) == ""
    why = gate.reason(_windows(20.0, 0.0)[0])
    assert why.startswith("out of domain: rotor channel noise") and "2 x the 2.0 us" in why
    assert NoiseGate.for_model(meta, 0.0) is None  # the margin 0 turns it off
    assert NoiseGate.for_model(tiny_meta(), 2.0) is None  # a card without rotor_noise


def test_a_flight_noisy_for_the_hold_stays_out_until_it_ends() -> None:
    meta = replace(tiny_meta(rotor_channel="pwm"), rotor_noise={"max": 2.0})
    gate = NoiseGate.for_model(meta, 2.0)
    assert gate is not None
    dom = NoiseDomain(gate, hold_s=1.0, period_s=0.1)  # 10 windows
    quiet, noisy = _windows(1.0, 0.0)[0], _windows(20.0, 0.0)[0]
    for _ in range(9):
        assert dom.reason(noisy) and not dom.latched
    assert dom.reason(quiet) == ""  # refused one by one, a quiet window still judged
    assert "until the flight ends" in dom.reason(noisy)  # the 10th noisy window
    assert "until the flight ends" in dom.reason(quiet)
    dom.reset()
    assert dom.reason(quiet) == ""


def test_the_card_keeps_rate_noise_and_refuses_a_bad_one(tmp_path: Path) -> None:
    path = make_test_model(tmp_path / "m.onnx", rotor_channel="pwm")
    assert read_metadata(path).rate_noise_max is None
    write_card(path, rate_noise={"flight_max": 1.2, "unit": "deg/s"})
    meta = read_metadata(path)
    assert meta.rate_noise_max == 1.2 and meta.noise_max is None
    data = meta.to_dict()
    data["rate_noise"] = {"flight_max": 0}
    with pytest.raises(ModelError, match="rate_noise.flight_max"):
        ModelMeta.from_dict(data)


def test_the_card_keeps_rotor_noise_and_refuses_a_bad_one(tmp_path: Path) -> None:
    path = make_test_model(tmp_path / "m.onnx", rotor_channel="pwm")
    assert read_metadata(path).noise_max is None
    assert "rotor_noise" not in read_metadata(path).to_dict()
    write_card(path, rotor_noise={"max": 3.5, "unit": "us", "windows": 10})
    meta = read_metadata(path)
    assert meta.noise_max == 3.5 and meta.rotor_noise["windows"] == 10
    data = meta.to_dict()
    data["rotor_noise"] = {"max": -1.0}
    with pytest.raises(ModelError, match="rotor_noise.max"):
        ModelMeta.from_dict(data)


def _replay(models: Path, tmp_path: Path, **cli: str) -> Daemon:
    pairs = {
        "link.url": str(FAULT_LOG),
        "model.models_dir": str(models),
        "model.noisy_models_dir": "off",
        "output.jsonl": str(tmp_path / "out.jsonl"),
        **cli,
    }
    d = Daemon(
        load_config(None, environ={}, cli=cli_overrides(pairs)),
        registry=CollectorRegistry(),
        notifier=Notifier(None),
        stdout=io.StringIO(),
    )
    asyncio.run(d.run())
    return d


def test_a_replay_beyond_the_card_s_noise_reads_unknown_with_the_reason(tmp_path: Path) -> None:
    models = tmp_path / "models"
    models.mkdir()
    path = make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    free = _replay(models, tmp_path)
    assert free.summary.valid > 0 and free.summary.alerts
    write_card(
        path, rotor_noise={"max": 1000.0, "unit": "rpm"}
    )  # a wide domain: every window judged as before
    wide = _replay(models, tmp_path)
    assert wide.summary.valid == free.summary.valid
    write_card(
        path, rotor_noise={"max": 0.001, "unit": "rpm"}
    )  # the simulated flight is noisier than that
    gated = _replay(models, tmp_path)
    assert gated.summary.valid == 0 and not gated.summary.alerts
    assert any("rotor channel noise" in why for why in gated.summary.reasons)
    off = _replay(models, tmp_path, **{"plausibility.noise_margin": "0"})
    assert off.summary.valid == free.summary.valid


@pytest.mark.parametrize("card", ["rotor", "rotor+rates"])
def test_the_batch_domain_refuses_what_the_flight_s_domain_refuses(card: str) -> None:
    """``domain_windows`` is ``NoiseDomain`` window by window: refused one by one, latched once
    the refused windows span the hold (or the flight's rates are too noisy), and afresh in a new
    segment (the daemon's flight ends at a gap)."""
    rates = {"flight_max": 1.5} if card == "rotor+rates" else {}
    meta = replace(tiny_meta(rotor_channel="pwm"), rotor_noise={"max": 2.0}, rate_noise=rates)
    gate = NoiseGate.for_model(meta, 2.0)
    assert gate is not None and (gate.rates is not None) == bool(rates)
    rng = np.random.default_rng(3)
    jitter = rng.choice([1.0, 20.0], size=60, p=[0.7, 0.3])
    x = np.concatenate([_windows(float(s), 0.0, seed=k)[:1] for k, s in enumerate(jitter)])
    shake = np.repeat([1.0, 6.0, 2.5], 20)  # deg/s: a quiet, a shaken and a middling flight
    x[:, :, RATES] = np.concatenate(
        [_shaken(float(d), seed=k)[:1, :, RATES] for k, d in enumerate(shake)]
    )
    segment = np.repeat([0, 1, 2], 20)
    got, _ = domain_windows(gate, 0.5, 0.1, x, segment)  # five windows held
    want = []
    dom = NoiseDomain(gate, 0.5, 0.1)
    for k in range(len(x)):
        if k and segment[k] != segment[k - 1]:
            dom.reset()
        want.append(bool(dom.reason(x[k])))
    assert got.tolist() == want
    assert 0 < sum(want) < len(want) and not all(want[-20:])  # a segment starts judged again
    assert all(want[20:40]) == bool(rates)  # the shaken flight: out from its start
    with pytest.raises(ValueError, match="segment"):
        domain_windows(gate, 0.5, 0.1, x, segment[:5])


def test_a_noisy_replay_is_judged_by_the_models_for_noisy_vehicles(tmp_path: Path) -> None:
    """The fixture flight is noisier than this card's training flights: with models for noisy
    vehicles it is judged by them once its domain is known (its first 10 s of windows UNKNOWN,
    each too noisy on its own), without them it reads UNKNOWN throughout, with the reason."""
    models, noisy = tmp_path / "models", tmp_path / "noisy"
    models.mkdir()
    noisy.mkdir()
    path = make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    write_card(path, rate_noise={"flight_max": 0.05, "unit": "deg/s"})
    make_test_model(noisy / "hexa-x-rpm.onnx", rotor_channel="rpm", name="noisy-test")
    free = _replay(models, tmp_path, **{"plausibility.noise_margin": "0"})
    off = _replay(models, tmp_path)
    assert off.summary.valid == 0 and not off.engine.noisy
    assert any("body-rate noise" in why for why in off.summary.reasons)
    handed = _replay(models, tmp_path, **{"model.noisy_models_dir": str(noisy)})
    assert handed.engine.noisy and handed.engine.model is not None
    assert handed.engine.model.meta.name == "noisy-test"
    held = 100  # plausibility.noise_s of windows at the model's 10 Hz
    assert handed.summary.valid == free.summary.valid - (held - 1)
    assert handed.summary.model.startswith("tiny-test") and len(handed.summary.noisy_from) == 1
    assert "judged by noisy-test test (noisy/hexa-x-rpm.onnx)" in handed.summary.text()
    broken = tmp_path / "broken"
    broken.mkdir()
    make_test_model(broken / "hexa-x-pwm.onnx", rotor_channel="pwm")  # serves no rpm vehicle
    none_fits = _replay(models, tmp_path, **{"model.noisy_models_dir": str(broken)})
    assert none_fits.summary.valid == 0 and not none_fits.engine.noisy


def test_a_window_refused_for_its_rates_still_counts_for_the_rotor_channels() -> None:
    """Before the flight's rates decide, a window refused for them still counts towards the
    rotor channels' hold: the flight and the batch latch at the same window."""
    meta = replace(
        tiny_meta(rotor_channel="pwm"), rotor_noise={"max": 2.0}, rate_noise={"flight_max": 1.5}
    )
    gate = NoiseGate.for_model(meta, 2.0)
    assert gate is not None
    jitter = [20.0, 20.0, 1.0, 20.0, 1.0, 20.0, 20.0, 1.0]  # rotor channels above the limit: 5
    shake = [6.0, 6.0] + [1.0] * 6  # rates above theirs on the first two windows only
    x = np.concatenate([_windows(j, 0.0, seed=k)[:1] for k, j in enumerate(jitter)])
    x[:, :, RATES] = np.concatenate([_shaken(d, seed=k)[:1, :, RATES] for k, d in enumerate(shake)])
    dom = NoiseDomain(gate, 0.5, 0.1)  # five windows held
    streaming = [dom.reason(w) for w in x]
    assert "this window's" in streaming[0] and streaming[2] == ""
    assert "until the flight ends" in streaming[6] and "rotor channel" in streaming[6]
    assert domain_windows(gate, 0.5, 0.1, x)[0].tolist() == [bool(w) for w in streaming]


@pytest.mark.parametrize("hold_s", ["10", "1000"], ids=["latched", "window-by-window"])
def test_evaluate_leaves_out_the_states_a_replay_refuses_for_noise(
    tmp_path: Path, hold_s: str
) -> None:
    """A card whose domain the simulated flight leaves on part of its windows: the daemon's
    replay and ``fdi-train evaluate``'s judge (``published_series``) leave out the same states
    and publish the same estimates on the others, the average reset after each gap in them."""
    from monitor.decision import DecisionConfig
    from monitor.model.baseline import BaselineConfig
    from monitor.model.infer import Model
    from monitor.pipeline.window import log_windows
    from training.evaluate import InFlightTally, Selection, make_judge, published_series

    models = tmp_path / "models"
    models.mkdir()
    path = make_test_model(models / "hexa-x-rpm.onnx", rotor_channel="rpm", bias=-0.03)
    write_card(path, rotor_noise={"max": 17.5, "unit": "rpm"})  # limit 35: about half above
    out = tmp_path / "out.jsonl"
    _replay(models, tmp_path, **{"output.jsonl": str(out), "plausibility.noise_s": hold_s})
    lines = [json.loads(s) for s in out.read_text().splitlines()]
    daemon = {round(float(ln["t_s"]), 3): ln for ln in lines}
    model = Model.load(path)
    j = make_judge(
        path,
        model,
        Selection([], "flight", False, {}),
        None,
        None,
        DecisionConfig(),
        1,
        BaselineConfig(),
        None,
        None,
    )
    j = replace(j, noise_s=float(hold_s))
    tl, w = log_windows(FAULT_LOG, j.cfg)
    t = np.asarray(w.t_end_s, np.float64)
    sev = published_series(j, "fixture", tl, w.x, t, None, InFlightTally(), w.segment)[0][0]
    refused = ~np.isfinite(sev).all(axis=1)
    assert 0 < refused.sum() < len(t)
    for k in range(len(t)):
        ln = daemon[round(float(t[k]), 3)]
        if refused[k]:
            assert ln["severity"] is None and "rotor channel noise" in ln["reason"]
        else:
            np.testing.assert_allclose(ln["severity"], sev[k], atol=2e-5)
    quiet = step_noise(w.x, model.meta.rotor_index) <= 35.0
    if hold_s == "1000":  # judged again after refused windows: the average starts afresh
        assert np.any(refused[:-1] & ~refused[1:]) and not np.any(refused & quiet)
    else:  # out for the rest of the flight once refused for 10 s, quiet windows too
        assert np.any(refused & quiet) and refused[-1]


@pytest.fixture(scope="module")
def hexa_logs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """One healthy hexa-X hover of 30 s, on the realistic simulator and on the simulator without
    its realism effects (the shipped hexa-X models' training flights); and a realistic one of
    40 s whose rotor 1 loses 28 % of its blade tip at 5 s."""
    from sitl.generate import GenerateOptions, generate

    out = tmp_path_factory.mktemp("hexa")
    for name, off, faults in (
        ("realistic", "", ()),
        ("quiet", "all", ()),
        ("damaged", "", ((1, 0.28, 5.0),)),  # a large tip loss: the realistic model names it
    ):
        generate(
            GenerateOptions(
                out=out / name,
                flights=1,
                seed=11,
                duration_s=40.0 if faults else 30.0,
                mission="hover",
                faults="single" if faults else "none",
                fixed_faults=faults,
                wind="light",
                realism_off=off,
                jobs=1,
                progress=False,
            )
        )
    return out


@pytest.mark.skipif(not (ROOT / "models" / "hexa-x-rpm.onnx").exists(), reason="no shipped models")
def test_the_shipped_hexa_models_hand_a_realistic_flight_to_the_realistic_ones(
    hexa_logs: Path, tmp_path: Path
) -> None:
    """The shipped hexa-X models were trained on the quiet simulator; a realistic vehicle's body
    rates put its flight out of their domain, and the ESC-rpm model of models/realistic judges
    it. A quiet flight stays with the shipped models."""
    for name, noisy in (("realistic", True), ("quiet", False)):
        log = hexa_logs / name / "flight_00000.bin"
        d = _replay(
            ROOT / "models", tmp_path, **{"link.url": str(log), "model.noisy_models_dir": ""}
        )
        assert d.engine.noisy is noisy, name
        assert d.engine.model is not None and d.engine.model.meta.rotor_channel == "rpm"
        assert d.engine.model.path.parent.name == ("realistic" if noisy else "models"), name
        assert d.summary.valid > 0


@pytest.mark.skipif(not (ROOT / "models" / "hexa-x-pwm.onnx").exists(), reason="no shipped models")
def test_a_realistic_hexa_read_from_its_motor_outputs_reads_unknown(
    hexa_logs: Path, tmp_path: Path
) -> None:
    """models/realistic has no motor-output model (the realistic pair names no validation fault
    at a level quiet for an hour): a realistic hexa-X judged from its motor outputs reads
    UNKNOWN once its flight leaves the shipped pair's domain, with the reason; the experimental
    pair judges it where the config asks for it."""
    pair = {
        "model.path": str(ROOT / "models" / "hexa-x-pwm.onnx"),
        "model.in_flight_path": str(ROOT / "models" / "hexa-x-pwm-inflight.onnx"),
    }
    log = str(hexa_logs / "realistic" / "flight_00000.bin")
    quiet = str(hexa_logs / "quiet" / "flight_00000.bin")
    default = str(ROOT / "models" / "realistic")
    d = _replay(
        ROOT / "models", tmp_path, **{"link.url": log, "model.noisy_models_dir": default, **pair}
    )
    assert not d.engine.noisy and d.summary.last is None  # nothing judged once the rates show
    assert any("body-rate noise" in why for why in d.summary.reasons)
    d = _replay(
        ROOT / "models", tmp_path, **{"link.url": quiet, "model.noisy_models_dir": default, **pair}
    )
    assert not d.engine.noisy and d.summary.valid > 0
    experimental = str(ROOT / "models" / "experimental")
    d = _replay(
        ROOT / "models",
        tmp_path,
        **{"link.url": log, "model.noisy_models_dir": experimental, **pair},
    )
    assert d.engine.noisy and d.engine.model is not None
    assert d.engine.model.path.parent.name == "experimental" and d.summary.valid > 0


@pytest.mark.skipif(not (ROOT / "models" / "hexa-x-rpm.onnx").exists(), reason="no shipped models")
def test_the_post_flight_report_says_when_the_realistic_models_judged(
    hexa_logs: Path, tmp_path: Path
) -> None:
    from monitor.__main__ import main as cli_main

    log = hexa_logs / "realistic" / "flight_00000.bin"
    assert cli_main(["report", "--out", str(tmp_path / "rep"), "--no-png", str(log)]) == 0
    page = (tmp_path / "rep" / "flight_00000.html").read_text()
    assert "noisy vehicle" in page and "realistic/hexa-x-rpm.onnx" in page
    assert "hexa-x-rpm.onnx" in page.split("noisy vehicle")[0]  # the vehicle's own model first


def test_the_pilot_reads_why_a_noisy_vehicle_is_unknown_within_a_statustext() -> None:
    from monitor.daemon import mavout
    from monitor.decision import MonitorState

    meta = replace(tiny_meta(rotor_channel="pwm"), rate_noise={"flight_max": 1.0})
    gate = NoiseGate.for_model(meta, 2.0)
    assert gate is not None and gate.rates is not None
    why = gate.rates.reason(5.0)
    _, text = mavout.monitor_text(MonitorState.UNKNOWN, why)
    assert text == "FDI: monitor UNKNOWN (vehicle noisier than model)" and len(text) <= 50
    _, other = mavout.monitor_text(MonitorState.UNKNOWN, "window filling 12/100")
    assert other == "FDI: monitor UNKNOWN (window filling 12/100)"
    _, noisy = mavout.noisy_text(True)
    assert len(noisy) <= 50 and len(mavout.noisy_text(False)[1]) <= 50


@pytest.mark.skipif(not (ROOT / "models" / "hexa-x-rpm.onnx").exists(), reason="no shipped models")
@pytest.mark.parametrize("flight", ["realistic", "damaged"])
def test_evaluate_scores_the_hand_over_as_the_daemon_publishes_it(
    hexa_logs: Path, tmp_path: Path, flight: str
) -> None:
    """A realistic flight replayed by the daemon with the shipped models (several-rotor model
    beside, models/realistic for a noisy flight) and judged by ``fdi-train evaluate``'s judge:
    the same UNKNOWN states, the same estimates before and after the hand-over, and the same
    rotor states from the alert rule that takes the realistic model's levels there."""
    from monitor.decision import DecisionConfig, RotorState, run_alert_rule
    from monitor.model.baseline import BaselineConfig
    from monitor.model.infer import Model
    from monitor.pipeline.window import log_windows
    from training.evaluate import (
        InFlightTally,
        Selection,
        decision_switches,
        make_judge,
        noise_domain,
        published_series,
    )

    log = hexa_logs / flight / "flight_00000.bin"
    out = tmp_path / "out.jsonl"
    d = _replay(
        ROOT / "models",
        tmp_path,
        **{"link.url": str(log), "output.jsonl": str(out), "model.noisy_models_dir": ""},
    )
    assert d.engine.noisy
    daemon = {
        round(float(ln["t_s"]), 3): ln for ln in map(json.loads, out.read_text().splitlines())
    }
    path = ROOT / "models" / "hexa-x-rpm.onnx"
    sel = Selection([], "flight", False, {})
    args = (None, None, DecisionConfig(), 1, BaselineConfig(), None, "auto")
    j = make_judge(path, Model.load(path), sel, *args, None, "auto")
    assert j.noisy is not None and j.noisy.model.path.parent.name == "realistic"
    tl, w = log_windows(log, j.cfg)
    t = np.asarray(w.t_end_s, np.float64)
    sev = published_series(j, flight, tl, w.x, t, None, InFlightTally(), w.segment)[0][0]
    judged = np.isfinite(sev).all(axis=1)
    switches = decision_switches(j, noise_domain(j, w.x, w.segment)[1], len(t))
    assert len(switches) == 1 and switches[0][1] == j.noisy.decision != j.decision
    assert judged[switches[0][0] :].all() and not judged[: switches[0][0]].any()
    states = run_alert_rule(j.decision, t, np.nan_to_num(sev), judged, switches).rotor_states
    for k in range(len(t)):
        ln = daemon[round(float(t[k]), 3)]
        if not judged[k]:
            assert ln["severity"] is None and "body-rate noise" in ln["reason"]
            continue
        np.testing.assert_allclose(ln["severity"], sev[k], atol=2e-5)
        names = [RotorState(v).name for v in states[k]]
        assert ln["rotor_states"] == names, (t[k], ln["rotor_states"], names)
    assert (flight == "damaged") == bool(states[:, 0].any())  # rotor 1 named, on that flight only
    none = make_judge(path, Model.load(path), sel, *args, None, None)
    assert none.noisy is None
    off = published_series(none, flight, tl, w.x, t, None, InFlightTally(), w.segment)[0][0]
    assert not np.isfinite(off).all(axis=1)[switches[0][0] :].any()  # not judged without it
