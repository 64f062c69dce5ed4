"""``monitor.model.baseline``: the flight's own baseline, learnt in the air, and the engine using it.

The tiny test model reads a rotor spinning 1 % faster than the mean as about 5 % severity, so a
trim of 0.5 % on one rotor (this flight's CG, say) reads 2 %: below the learning limit (3 %), and
gone once the baseline is learnt; a damage after it still reads."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from monitor.daemon.config import cli_overrides, load_config
from monitor.daemon.engine import Engine, Evaluation
from monitor.decision import DecisionConfig, smooth_series
from monitor.errors import ConfigError
from monitor.model.baseline import BaselineConfig, BaselineStore, InFlightBaseline, flight_published
from monitor.model.calibrate import Calibration
from monitor.model.infer import Model
from monitor.pipeline.frames import FRAMES
from training.fixtures import make_test_model

RATE = 10.0


@pytest.fixture(scope="module")
def model(tmp_path_factory: pytest.TempPathFactory) -> Model:
    return Model.load(make_test_model(tmp_path_factory.mktemp("m") / "hexa-x-rpm.onnx"))


def flight(
    model: Model,
    trim: float,
    damage_at: int | None = None,
    n: int = 120,
    unsteady: tuple[int, int] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``n`` windows (stride 1) of a hover: rotor 2 ``trim`` faster than the rest, rotor 5 2 %
    faster from state ``damage_at`` on; states in ``unsteady`` (first, last) rolling fast."""
    meta = model.meta
    t_len, f = meta.window, len(meta.feature_names)
    states = np.zeros((t_len + n - 1, f), dtype=np.float32)
    rotors = meta.rotor_index
    states[:, rotors] = 5000.0
    states[:, rotors[1]] = 5000.0 * (1.0 + trim)
    if damage_at is not None:
        states[damage_at:, rotors[4]] = 5100.0
    if unsteady is not None:
        states[unsteady[0] : unsteady[1], meta.feature_names.index("p")] = 0.5
    x = np.stack([states[i : i + t_len] for i in range(n)])
    t_end = (np.arange(n) + t_len) / RATE
    return x, t_end


def make_baseline(model: Model, cfg: BaselineConfig) -> InFlightBaseline:
    meta = model.meta
    return InFlightBaseline(
        cfg, meta.frame, meta.rotor_channel, meta.feature_names, meta.rotor_index, RATE
    )


def test_learns_the_flight_trim_and_still_sees_a_later_damage(model: Model) -> None:
    # 250 steady states: the first window holds 100, each later one adds one -> learnt at
    # window 150; the rotor-2 trim (2 %) is gone after it, the rotor-5 damage (from state 300,
    # in windows 201 on) is not
    x, t = flight(model, 0.005, damage_at=300, n=260)
    bl = make_baseline(model, BaselineConfig(enabled=True, steady_states=250))
    sev = flight_published(model, x, t, 0.0, None, bl)[0]
    assert bl.state == "ready" and bl.ready_t_s == pytest.approx(t[150])
    assert sev[:151, 1].min() > 0.015  # the trim read as damage until then
    assert np.abs(sev[151:, 1]).max() < 2e-3  # then removed
    assert sev[-1, 4] > 0.04  # the later damage is seen (the tiny model reads the window mean)
    assert sev[151:201, 4].max() < 2e-3  # and not before it


def test_unsteady_states_do_not_count(model: Model) -> None:
    x, t = flight(model, 0.005, unsteady=(0, 100))  # the first window rolls throughout
    bl = make_baseline(model, BaselineConfig(enabled=True, steady_states=50))
    flight_published(model, x, t, 0.0, None, bl)
    assert bl.ready_t_s == pytest.approx(t[50])  # windows 1..50 add one steady state each


def reference(model: Model) -> Calibration:
    """A reference of equal shares: the vehicle's calibration says every rotor is alike."""
    return Calibration(model.meta.frame, model.meta.rotor_channel, (1.0,) * model.meta.rotor_count)


def test_a_vehicle_that_reads_damaged_against_its_reference_is_judged_without_it(
    model: Model,
) -> None:
    x, t = flight(model, 0.01)  # 4 %: above the 3 % limit from the first window
    bl = make_baseline(model, BaselineConfig(enabled=True, steady_states=250))
    ref = reference(model)
    sev = flight_published(model, x, t, 1.0, ref, bl)[0]
    assert bl.referenced and bl.state == "abandoned" and bl.calibration is None
    want = smooth_series(1.0, t, model.predict(x, calibration=ref).severity)[0]
    np.testing.assert_allclose(sev, want, atol=1e-7)
    assert sev[-1, 1] > 0.035


def test_without_a_reference_a_healthy_spread_is_learnt_and_a_large_damage_trips(
    model: Model,
) -> None:
    """No calibration, no earlier flights: the uncalibrated estimate reads the vehicle's own
    spread (here 4 %), which must not stop it learning; only ``unreferenced_max_severity``
    (15 %) at take-off does."""
    cfg = BaselineConfig(enabled=True, steady_states=150)
    x, t = flight(model, 0.01)
    bl = make_baseline(model, cfg)
    sev = flight_published(model, x, t, 1.0, None, bl)[0]
    assert not bl.referenced and bl.state == "ready" and bl.abandoned_flights == 0
    assert np.abs(sev[-1]).max() < 2e-3  # the spread is the flight's baseline
    x, t = flight(model, 0.04)  # 16 %: a damage at take-off above the limit
    bl = make_baseline(model, cfg)
    flight_published(model, x, t, 1.0, None, bl)
    assert bl.state == "abandoned"


@pytest.mark.parametrize("batch", [1, 7, 256])
def test_engine_publishes_what_flight_published_computes(model: Model, batch: int) -> None:
    """The daemon's engine (batched model calls or not) and the offline rule give one series;
    "no state" ends the flight: the next learns afresh from the vehicle's own calibration."""
    x, t = flight(model, 0.005, damage_at=300, n=260)
    cfg = BaselineConfig(enabled=True, steady_states=250)
    want = flight_published(model, x, t, 1.0, None, make_baseline(model, cfg))[0]
    got: list[Evaluation] = []
    eng = Engine(
        DecisionConfig(),
        lambda frame, channel: model,
        got.append,
        live_detect=False,
        batch=batch,
        in_flight_baseline=cfg,
    )
    eng.configure(FRAMES["hexa-x"], "rpm")
    for k in range(len(t)):
        eng.push_window(float(t[k]), x[k])
    eng.flush()
    assert eng.baseline is not None and eng.baseline.state == "ready"
    assert eng.model_calibration is eng.baseline.calibration
    sev = np.array([ev.severity for ev in got])
    np.testing.assert_allclose(sev, want, atol=1e-6)
    eng.push_unknown(float(t[-1]) + 5.0, "no state (disarmed)")
    eng.flush()
    assert eng.baseline.state == "learning" and eng.model_calibration is None


def test_stale_inputs_keep_the_baseline(model: Model) -> None:
    x, t = flight(model, 0.005, n=60)
    eng = Engine(
        DecisionConfig(),
        lambda frame, channel: model,
        lambda ev: None,
        live_detect=False,
        in_flight_baseline=BaselineConfig(enabled=True),
    )
    eng.configure(FRAMES["hexa-x"], "rpm")
    eng.push_window(float(t[0]), x[0])
    assert eng.baseline is not None and eng.baseline.state == "ready"
    eng.push_unknown(float(t[1]), "stale: ekf")
    assert eng.baseline.state == "ready" and eng.model_calibration is eng.baseline.calibration


def test_on_by_default_for_motor_outputs_only(model: Model, tmp_path: Path) -> None:
    eng = Engine(DecisionConfig(), lambda frame, channel: model, lambda ev: None, live_detect=False)
    eng.configure(FRAMES["hexa-x"], "rpm")
    assert eng.baseline is None and eng.baseline_state == -1
    pwm = Model.load(make_test_model(tmp_path / "hexa-x-pwm.onnx", rotor_channel="pwm"))
    for cfg, on in ((BaselineConfig(), True), (BaselineConfig(motor_outputs=False), False)):
        eng = Engine(
            DecisionConfig(),
            lambda frame, channel: pwm,
            lambda ev: None,
            live_detect=False,
            in_flight_baseline=cfg,
        )
        eng.configure(FRAMES["hexa-x"], "pwm")
        assert (eng.baseline is not None) == on


def test_config_keys_and_bad_values() -> None:
    cfg = load_config(
        None,
        environ={"FDI_IN_FLIGHT_BASELINE_STEADY_STATES": "80"},
        cli=cli_overrides({"in_flight_baseline.enabled": "true"}),
    )
    assert cfg.in_flight_baseline == BaselineConfig(enabled=True, steady_states=80)
    for bad in (
        {"steady_states": 5},
        {"max_severity": 0.0},
        {"max_severity": True},
        {"enabled": "yes"},
        {"motor_outputs": 1},
    ):
        with pytest.raises(ConfigError, match="in_flight_baseline"):
            BaselineConfig(**bad)  # type: ignore[arg-type]


def test_daemon_flag(tmp_path: Path) -> None:
    from monitor.daemon.live import build_parser, cli_pairs

    def baseline(*flags: str) -> BaselineConfig:
        args = build_parser().parse_args(["--connect", "x.bin", *flags])
        return load_config(None, environ={}, cli=cli_overrides(cli_pairs(args))).in_flight_baseline

    assert baseline() == BaselineConfig()  # motor outputs only
    assert baseline("--in-flight-baseline").active("rpm")
    off = baseline("--no-in-flight-baseline")
    assert not off.active("rpm") and not off.active("pwm")
    with pytest.raises(SystemExit):
        baseline("--in-flight-baseline", "--no-in-flight-baseline")


@pytest.fixture(scope="module")
def after_model(tmp_path_factory: pytest.TempPathFactory) -> Model:
    """A stand-in for a model trained for after the in-flight baseline: reads 1 point more."""
    path = tmp_path_factory.mktemp("a") / "hexa-x-rpm-inflight.onnx"
    return Model.load(make_test_model(path, bias=0.01, after_in_flight_baseline=True))


def test_the_model_for_after_the_baseline_takes_over(model: Model, after_model: Model) -> None:
    x, t = flight(model, 0.005, damage_at=300, n=260)
    cfg = BaselineConfig(enabled=True, steady_states=250)
    want = flight_published(model, x, t, 0.0, None, make_baseline(model, cfg), after_model)[0]
    same = flight_published(model, x, t, 0.0, None, make_baseline(model, cfg))[0]
    np.testing.assert_allclose(want[:151], same[:151], atol=1e-7)  # until it is learnt
    # then the other model's: 1 point more (before the damage, and on the damaged rotor after it)
    np.testing.assert_allclose(want[151:201] - same[151:201], 0.01, atol=2e-4)
    np.testing.assert_allclose(want[-1, 4] - same[-1, 4], 0.01, atol=2e-4)
    for batch in (1, 64):
        eng, got_sev = _engine_run(model, after_model, cfg, x, t, batch)
        assert eng.after_model is after_model
        np.testing.assert_allclose(got_sev, want, atol=1e-6)


def _engine_run(
    model: Model, after: Model, cfg: BaselineConfig, x: np.ndarray, t: np.ndarray, batch: int = 1
) -> tuple[Engine, np.ndarray]:
    """The engine fed a flight's windows with ``after`` for after the baseline: it and the
    severities it published."""
    got: list[Evaluation] = []
    eng = Engine(
        DecisionConfig(smooth_s=0.0),
        lambda frame, channel: model,
        got.append,
        live_detect=False,
        batch=batch,
        in_flight_baseline=cfg,
        in_flight_picker=lambda frame, channel: after,
    )
    eng.configure(FRAMES["hexa-x"], "rpm")
    for k in range(len(t)):
        eng.push_window(float(t[k]), x[k])
    eng.flush()
    return eng, np.array([ev.severity for ev in got])


def test_the_baseline_learns_from_as_many_states_as_the_after_model_was_trained_with(
    model: Model, after_model: Model
) -> None:
    """The after-model's card names its training flights' baseline length: the daemon learns
    from as many steady states, whatever its config says."""
    training = {"config": {"calibrate_flights": True, "baseline_steady_states": 150}}
    after = Model(
        after_model.session, replace(after_model.meta, training=training), after_model.path
    )
    assert (
        after.meta.baseline_steady_states == 150 and after_model.meta.baseline_steady_states is None
    )
    x, t = flight(model, 0.005, n=200)
    cfg = BaselineConfig(enabled=True, steady_states=250)
    want_cfg = replace(cfg, steady_states=150)
    assert cfg.for_after_model(after) == want_cfg and cfg.for_after_model(after_model) is cfg
    want = flight_published(model, x, t, 0.0, None, make_baseline(model, want_cfg), after)[0]
    eng, got_sev = _engine_run(model, after, cfg, x, t)
    assert eng.baseline is not None and eng.baseline.cfg.steady_states == 150

    np.testing.assert_allclose(got_sev, want, atol=1e-6)
    # learnt at 150 states (window 50): then the after-model's 1 point more on the untrimmed rotors
    untrimmed = [0, 2, 3, 4, 5]
    np.testing.assert_allclose(got_sev[60, untrimmed] - got_sev[40, untrimmed], 0.01, atol=2e-4)


def test_a_model_for_after_the_baseline_is_never_the_model(
    model: Model, after_model: Model
) -> None:
    eng = Engine(
        DecisionConfig(),
        lambda frame, channel: after_model,
        lambda ev: None,
        live_detect=False,
        in_flight_baseline=BaselineConfig(enabled=True),
    )
    eng.configure(FRAMES["hexa-x"], "rpm")
    assert eng.model is None and "in-flight baseline only" in eng.domain_error
    # and a plain model offered for after it is refused (logged): the model judges throughout
    eng = Engine(
        DecisionConfig(),
        lambda frame, channel: model,
        lambda ev: None,
        live_detect=False,
        in_flight_baseline=BaselineConfig(enabled=True),
        in_flight_picker=lambda frame, channel: model,
    )
    eng.configure(FRAMES["hexa-x"], "rpm")
    assert eng.model is model and eng.after_model is None


@pytest.mark.parametrize("preload", [True, False])
def test_shipped_models_keep_the_two_roles_apart(tmp_path: Path, preload: bool) -> None:
    from monitor.model.infer import ShippedModels

    d = tmp_path / "models"
    d.mkdir()
    make_test_model(d / "hexa-x-pwm.onnx", rotor_channel="pwm")
    make_test_model(
        d / "hexa-x-pwm-inflight.onnx", rotor_channel="pwm", after_in_flight_baseline=True
    )
    make_test_model(d / "hexa-x-rpm.onnx", rotor_channel="rpm")
    picker = ShippedModels("", str(d))
    if preload:
        assert picker.preload() == 3
    hexa = FRAMES["hexa-x"]
    assert not picker(hexa, "pwm").meta.after_in_flight_baseline
    after = picker.in_flight(hexa, "pwm")
    assert after is not None and after.path.name == "hexa-x-pwm-inflight.onnx"
    assert picker.in_flight(hexa, "rpm") is None  # none shipped: the model judges throughout
    own = ShippedModels(str(d / "hexa-x-pwm.onnx"), str(d))
    assert own.in_flight(hexa, "pwm") is None  # a model of one's own: no shipped one beside it
    both = ShippedModels(str(d / "hexa-x-pwm.onnx"), str(d), str(d / "hexa-x-pwm-inflight.onnx"))
    assert both.in_flight(hexa, "pwm") is not None


def test_a_fault_before_the_baseline_is_learnt_keeps_the_states_before_it(model: Model) -> None:
    """``partial_min_states``: the estimate reads the limit before ``steady_states`` are in; the
    steady states learnt more than ``partial_margin_s`` before are the baseline, if enough."""
    x, t = flight(model, 0.005, damage_at=130, n=120)  # rotor 5 +2 % from state 130 (13 s)
    trip_cfg = {"enabled": True, "steady_states": 250, "max_severity": 0.03}
    plain = make_baseline(model, BaselineConfig(**trip_cfg, partial_min_states=0))  # type: ignore[arg-type]
    flight_published(model, x, t, 0.0, reference(model), plain)
    assert plain.state == "abandoned"
    # the tiny model reads the window's mean: it trips 3.6 s after the onset, so 6 s of margin
    for margin, kmin, ready in ((6.0, 100, True), (6.0, 200, False)):
        bl = make_baseline(
            model, BaselineConfig(**trip_cfg, partial_min_states=kmin, partial_margin_s=margin)
        )  # type: ignore[arg-type]
        sev = flight_published(model, x, t, 0.0, reference(model), bl)[0]
        assert (bl.state == "ready") == ready
        if ready:
            assert bl.calibration is not None and bl.ready_t_s is not None
            assert bl.calibration.n_states <= 130  # none of the damaged states
            k = int(np.searchsorted(t, bl.ready_t_s))
            assert np.abs(sev[k + 1 :, 1]).max() < 2e-3  # the rotor-2 trim gone, the damage not
            assert sev[-1, 4] > 0.04


def test_the_store_gives_later_flights_a_reference(model: Model, tmp_path: Path) -> None:
    """``in_flight_baseline.store``: a learnt baseline is kept on disk; the vehicle's next flight
    (a new engine: the daemon restarted) uses the stored baselines' median as its reference, so
    a damage present at take-off reads against it and trips the 3 % check."""
    store = tmp_path / "vehicle-baselines.yaml"
    cfg = BaselineConfig(enabled=True, steady_states=100, store=str(store))

    def fly(x: np.ndarray, t: np.ndarray) -> Engine:
        eng = Engine(
            DecisionConfig(),
            lambda frame, channel: model,
            lambda ev: None,
            live_detect=False,
            in_flight_baseline=cfg,
        )
        eng.configure(FRAMES["hexa-x"], "rpm")
        for k in range(len(t)):
            eng.push_window(float(t[k]), x[k])
        eng.flush()
        return eng

    first = fly(*flight(model, 0.01, n=60))  # a healthy 4 % spread: no reference yet, learnt
    assert first.baseline is not None and first.baseline.state == "ready"
    assert not first.baseline.referenced and store.is_file()
    ref = BaselineStore(store).reference("hexa-x", "rpm")
    assert ref is not None and ref.share[1] == pytest.approx(max(ref.share))
    healthy = fly(*flight(model, 0.01, n=60))  # the same spread against the reference: learnt
    assert healthy.baseline is not None and healthy.baseline.referenced
    assert healthy.baseline.state == "ready"
    x, t = flight(model, 0.01, damage_at=0, n=60)  # rotor 5 damaged from take-off
    damaged = fly(x, t)
    assert damaged.baseline is not None and damaged.baseline.state == "abandoned"
    store.write_text("flights: [oops")  # unreadable: treated as empty, never a crash
    assert BaselineStore(store).reference("hexa-x", "rpm") is None
