"""Parameters as a timeline: each SERVOn_FUNCTION from the instant it is set, on synthetic logs
(batch and streaming paths identical across a change) and on the ArduPilot SITL hexa log whose
SERVO1_FUNCTION changes from 33 to 1 at 17.0 s."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from _helpers import HEXA_PARAMS, synthetic_samples, to_logdata
from test_streaming_identity import SMALL, assert_identical

from monitor.daemon.engine import Engine, Evaluation
from monitor.daemon.replay import _configure
from monitor.decision import DecisionConfig
from monitor.logs.logdata import LogData, Sample
from monitor.model.infer import Model
from monitor.pipeline.params import ParamTimeline
from monitor.pipeline.timeline import build_timeline
from training.fixtures import make_test_model

T_CHANGE_S = 20.0


def test_param_timeline_takes_each_value_from_its_record() -> None:
    records = [
        (0.0, "SERVO1_FUNCTION", 33.0),
        (0.0, "MOT_PWM_MIN", 1000.0),
        (0.0, "SERVO2_FUNCTION", 34.0),
        (5.0, "SERVO1_FUNCTION", 33.0),  # written again, unchanged: no change
        (17.0, "SERVO1_FUNCTION", 1.0),
        (17.0, "SERVO2_FUNCTION", 0.0),
        (30.0, "STAT_RUNTIME", 9.0),
    ]
    params = ParamTimeline.from_records(records, {"FRAME_CLASS": 2.0, "SERVO1_FUNCTION": 1.0})
    assert params.initial == {
        "SERVO1_FUNCTION": 33.0,
        "MOT_PWM_MIN": 1000.0,
        "SERVO2_FUNCTION": 34.0,
        "STAT_RUNTIME": 9.0,  # first written late: its first value holds from the start
        "FRAME_CLASS": 2.0,  # no record: the final value
    }
    assert params.at(16.9)["SERVO1_FUNCTION"] == 33.0
    assert params.at(17.0)["SERVO1_FUNCTION"] == 1.0
    epochs = params.epochs(re.compile(r"SERVO\d+_FUNCTION"))
    assert [t for t, _ in epochs] == [-math.inf, 17.0]  # one epoch per instant of change
    assert epochs[1][1]["SERVO1_FUNCTION"] == 1.0 and epochs[1][1]["SERVO2_FUNCTION"] == 0.0
    assert len(params.changes) == 2
    assert set(epochs[0][1]) == {"SERVO1_FUNCTION", "SERVO2_FUNCTION"}  # the selected only


def _changed_log(changes: dict[str, float]) -> tuple[LogData, list[Sample]]:
    """The synthetic hexa with ``changes`` applied at T_CHANGE_S (the log's PARM records)."""
    samples = synthetic_samples(duration_s=45.0, rpm=False)
    params = dict(HEXA_PARAMS)
    log = to_logdata(samples, {**params, **changes})  # final values
    log.param_records = [(0.0, k, v) for k, v in params.items()] + [
        (T_CHANGE_S, k, v) for k, v in changes.items()
    ]
    return log, samples


def test_a_motor_moved_to_another_output_changes_the_map_from_that_instant() -> None:
    """Motor 1 moves from output 1 to output 7 at 20 s: states before read c1, states after c7;
    the change splits the timeline, and both paths give the same windows."""
    log, samples = _changed_log({"SERVO1_FUNCTION": 0.0, "SERVO7_FUNCTION": 33.0})
    tl = build_timeline(log, SMALL)
    assert [e.sources[0] for e in tl.motor_epochs] == [("motors", "c1"), ("motors", "c7")]
    assert any("SERVOn_FUNCTION changes at 20.0 s" in w for w in tl.warnings)
    assert all(s.t_s[-1] < T_CHANGE_S or s.t_s[0] >= T_CHANGE_S for s in tl.segments)
    motors = log.streams["motors"]
    col = tl.feature_names.index("rotor1")
    for seg in tl.segments:
        out = "c1" if seg.t_s[0] < T_CHANGE_S else "c7"
        expected = np.interp(seg.t_s, motors.t_s, motors.values[out])
        np.testing.assert_allclose(seg.states[:, col], expected, atol=1e-9)
    assert {s.t_s[0] >= T_CHANGE_S for s in tl.segments} == {False, True}
    assert_identical(log, samples, SMALL)


def test_without_records_the_final_parameters_hold_throughout() -> None:
    log, _ = _changed_log({"SERVO1_FUNCTION": 0.0, "SERVO7_FUNCTION": 33.0})
    log.param_records = []
    tl = build_timeline(log, SMALL)
    assert len(tl.motor_epochs) == 1 and tl.rotor_sources[0] == ("motors", "c7")


def _engine(tmp_path: Path) -> tuple[Engine, list[Evaluation]]:
    model = Model.load(make_test_model(tmp_path / "m.onnx", rotor_channel="pwm"))
    got: list[Evaluation] = []
    return Engine(DecisionConfig(), lambda frame, channel: model, got.append), got


def test_a_motor_taken_from_the_autopilot_mid_flight_leaves_the_states_before_judged(
    tmp_path: Path,
) -> None:
    """SERVO1_FUNCTION 33 -> 1 (passthrough) at 20 s: judged before, UNKNOWN after, with why."""
    log, samples = _changed_log({"SERVO1_FUNCTION": 1.0})
    assert_identical(log, samples, SMALL)
    engine, got = _engine(tmp_path)
    _configure(engine, log)
    assert engine.domain_error == ""
    for s in samples:
        engine.push(s)
    engine.flush()
    valid = [e for e in got if e.severity is not None]
    after = [e for e in got if e.t_s >= T_CHANGE_S]
    assert valid and max(e.t_s for e in valid) < T_CHANGE_S
    assert after and all(e.severity is None for e in after)
    assert all("motor 1 on no output channel" in e.reason for e in after)
    assert all("from 20.0 s" in e.reason for e in after)


def test_a_motor_on_no_output_from_the_start_is_out_of_domain_throughout(
    tmp_path: Path,
) -> None:
    log, samples = _changed_log({})
    log.params["SERVO1_FUNCTION"] = 1.0
    log.param_records = [(0.0, k, v) for k, v in log.params.items()]
    engine, got = _engine(tmp_path)
    _configure(engine, log)
    assert "motor 1 on no output channel" in engine.domain_error


def test_sitl_hexa_is_judged_until_its_motor_is_taken_away(real_logs_dir: Path) -> None:
    """hexax_rrc_sitl_m1_fail_crash.bin: SERVO1_FUNCTION 33 -> 1 at 17.0 s (SOURCES.md)."""
    from monitor.logs.readers import load_log

    log = load_log(real_logs_dir / "hexax_rrc_sitl_m1_fail_crash.bin")
    assert log.params["SERVO1_FUNCTION"] == 1.0  # the final value
    params = ParamTimeline.from_log(log)
    assert params.initial["SERVO1_FUNCTION"] == 33.0
    tl = build_timeline(log)
    assert [e.unmapped for e in tl.motor_epochs] == [(), (1,)]
    t_change = tl.motor_epochs[1].t_start_s
    assert 16.9 < t_change < 17.1
    assert sum(len(s) for s in tl.segments if s.t_s[-1] < t_change) > 100  # in flight before


@pytest.mark.parametrize("speed", [None, 1000.0])
def test_sitl_hexa_replay_judges_the_first_17_s(
    real_logs_dir: Path, tmp_path: Path, speed: float | None
) -> None:
    import asyncio

    from monitor.daemon.replay import Summary, emitter, run_replay

    models = Path(__file__).resolve().parents[2] / "models"
    engine, _ = _engine(tmp_path)
    if (models / "hexa-x-pwm.onnx").exists():
        model = Model.load(models / "hexa-x-pwm.onnx")
        engine.picker = lambda frame, channel: model
    summary = Summary(source="sitl", rotor_count=6)
    engine.on_eval = emitter(summary, None)
    log = real_logs_dir / "hexax_rrc_sitl_m1_fail_crash.bin"
    asyncio.run(run_replay(log, engine, summary, speed, asyncio.Event()))
    assert engine.domain_error == ""
    assert summary.valid > 0
    assert summary.last is not None and summary.last.t_s < 17.1
    assert any("from 17.0 s" in why for why in summary.reasons), summary.text()


def test_a_live_param_value_moving_a_motor_changes_the_map_from_then(tmp_path: Path) -> None:
    """Live: PARAM_VALUE SERVO1_FUNCTION = 0 then SERVO7_FUNCTION = 33 mid-flight: the motor map
    follows from then on (rotor 1 read from output 7), the states before stay the old map's."""
    from monitor.pipeline.frames import FRAMES

    samples = synthetic_samples(duration_s=45.0, rpm=False)
    engine, got = _engine(tmp_path)
    for name, value in HEXA_PARAMS.items():
        engine.set_param(name, value)
    engine.configure(FRAMES["hexa-x"], "pwm")
    assert engine.pipe is not None and engine.pipe.rotor_sources[0] == ("motors", "c1")
    first = engine.pipe
    for s in samples:
        if s.t_s >= T_CHANGE_S and engine.pipe is first:
            engine.set_param("SERVO9_FUNCTION", 0.0)  # no motor moves: the same pipeline
            assert engine.pipe is first
            engine.set_param("SERVO1_FUNCTION", 0.0)
            engine.set_param("SERVO7_FUNCTION", 33.0)
        engine.push(s)
    engine.flush()
    assert engine.pipe is not first and engine.pipe.rotor_sources[0] == ("motors", "c7")
    valid = [e.t_s for e in got if e.severity is not None]
    assert min(valid) < T_CHANGE_S < max(valid)  # judged with the old map, then the new one
