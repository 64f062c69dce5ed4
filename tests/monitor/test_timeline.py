"""monitor.pipeline.timeline on synthetic decoded logs (``_helpers.synthetic_samples``), with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _helpers import QUAD_PARAMS, flight_profile, hexa_log, synthetic_samples, to_logdata

from monitor.errors import ConfigError, FrameError, MissingDataError
from monitor.logs.logdata import Sample
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import FRAMES, detect_frame
from monitor.pipeline.resample import (
    FEATURES_BASE,
    clean_stream,
    unwrap_continue,
    wrap_pi,
    wrap_pi_inplace,
)
from monitor.pipeline.timeline import (
    NO_RPM_WARNING,
    build_timeline,
    feature_names,
    motor_outputs,
)

# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("rate_hz", 0.0),
        ("rate_hz", math.nan),
        ("window", 1),
        ("window", 10.5),
        ("stride", 0),
        ("max_gap_s", -1.0),
        ("spin_pwm_us", -5.0),
        ("spin_rpm", math.inf),
        ("rotor_channel", "esc"),
        ("stride", True),
    ],
)
def test_config_rejects_bad_values_naming_the_field(field: str, value: object) -> None:
    with pytest.raises(ConfigError, match=field):
        PipelineConfig(**{field: value})  # type: ignore[arg-type]


def test_config_defaults_and_frozen() -> None:
    cfg = PipelineConfig()
    assert (cfg.rate_hz, cfg.window, cfg.stride, cfg.max_gap_s) == (10.0, 100, 1, 1.0)
    with pytest.raises(AttributeError):
        cfg.window = 50  # type: ignore[misc]


def test_feature_order() -> None:
    assert feature_names(6) == FEATURES_BASE + tuple(f"rotor{i}" for i in range(1, 7))
    assert len(feature_names(4)) == 16


def test_detect_frame_variants() -> None:
    assert detect_frame({"FRAME_CLASS": 2, "FRAME_TYPE": 14}, []).name == "hexa-cw-x"
    assert detect_frame({"FRAME_CLASS": 2, "FRAME_TYPE": 0}, []).name == "hexa-plus"
    assert detect_frame({"FRAME": 1}, [(0.0, "Frame: QUAD")]).name == "quad-x"
    assert detect_frame({"FRAME": 1}, []).name == "quad-x"  # 3.4 quad build, no message
    assert detect_frame({"FRAME": 0}, [(1.0, "Frame: HEXA")]).name == "hexa-plus"
    assert detect_frame({}, [(1.0, "Frame: HEXA/CW_X")]).name == "hexa-cw-x"
    assert detect_frame({"FRAME_CLASS": 3, "FRAME_TYPE": 1}, []).name == "octa-x"
    assert detect_frame({"FRAME_CLASS": 4, "FRAME_TYPE": 1}, []).name == "octa-quad-x"
    assert detect_frame({}, [(1.0, "Frame: OCTAQUAD/X")]).name == "octa-quad-x"
    for params in ({"FRAME_CLASS": 7, "FRAME_TYPE": 0}, {"FRAME_CLASS": 0}, {}):
        with pytest.raises(FrameError):
            detect_frame(params, [])


def test_motor_outputs_follow_servo_functions() -> None:
    frame = FRAMES["quad-x"]
    params = {"SERVO1_FUNCTION": 34, "SERVO2_FUNCTION": 33, "SERVO5_FUNCTION": 35}
    params |= {"SERVO4_FUNCTION": 36, "SERVO3_FUNCTION": 0}
    channels, warnings = motor_outputs(frame, params)
    assert channels == (2, 1, 5, 4) and not warnings
    # a motor taken away (passthrough, as in the rrc SITL logs): its own output, with a warning
    channels, warnings = motor_outputs(frame, params | {"SERVO5_FUNCTION": 1})
    assert channels == (2, 1, 3, 4) and "motor 3" in warnings[0]
    channels, warnings = motor_outputs(frame, {})
    assert channels == (1, 2, 3, 4) and warnings


def test_timeline_shape_channel_and_in_flight_only() -> None:
    tl = build_timeline(hexa_log())
    assert tl.frame.name == "hexa-x" and tl.rotor_count == 6 and tl.rotor_channel == "rpm"
    assert tl.feature_names == feature_names(6)
    assert len(tl.segments) == 1
    seg = tl.segments[0]
    assert seg.states.shape == (len(seg), 18) and seg.states.dtype == np.float64
    # take-off at 5 s, landing at 36 s (40 s flight): only the part with rotors at flight speed
    assert 4.9 < seg.t_s[0] < 5.2 and 35.8 < seg.t_s[-1] < 36.1
    assert np.allclose(np.diff(seg.t_s), 0.1)
    assert np.allclose(seg.t_s * 10.0, np.round(seg.t_s * 10.0))  # on the k / rate grid
    assert math.isclose(tl.flight_s, len(seg) / 10.0)
    assert not any(NO_RPM_WARNING in w for w in tl.warnings)


def test_interpolated_values_are_right() -> None:
    tl = build_timeline(hexa_log())
    seg = tl.segments[0]
    i = len(seg) // 2
    t = seg.t_s[i]
    # linear interpolation between samples 0.1 s apart of smooth signals: close to the truth
    truth = flight_profile(t, 40.0)
    state = dict(zip(tl.feature_names, seg.states[i], strict=True))
    for key in ("pn", "pe", "pd", "roll", "pitch", "p", "q", "r"):
        assert state[key] == pytest.approx(truth[key], abs=2e-3), key
    assert abs(wrap_pi(np.array([state["yaw"] - truth["yaw"]]))[0]) < 1e-3
    # body velocity: R(roll, pitch, yaw)^T v_ned
    r, p, y = state["roll"], state["pitch"], state["yaw"]
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    v_ned = np.array([truth["vn"], truth["ve"], truth["vd"]])
    v_body = (rz @ ry @ rx).T @ v_ned
    assert np.allclose([state["u"], state["v"], state["w"]], v_body, atol=5e-3)
    rpm = [state[f"rotor{k}"] for k in range(1, 7)]
    assert all(5000 < v < 5400 for v in rpm)


def test_body_velocity_heading_east() -> None:
    # yaw 90 deg (nose east), moving north: the velocity points out of the left side (v < 0)
    from monitor.pipeline.resample import ned_to_body

    z = np.zeros(1)
    uvw = ned_to_body(z, z, np.full(1, math.pi / 2), np.array([[1.0, 0.0, 0.0]]))
    assert np.allclose(uvw, [[0.0, -1.0, 0.0]], atol=1e-12)


def test_yaw_interpolates_across_pi() -> None:
    # samples at +3.1 and -3.1 rad: the midpoint is near +-pi, not 0
    samples = synthetic_samples()
    tl = build_timeline(to_logdata(samples))
    yaw = tl.segments[0].states[:, 5]
    assert np.all(np.abs(yaw) <= math.pi)
    steps = np.abs(wrap_pi(np.diff(yaw)))
    assert steps.max() < 0.07  # 0.6 rad/s at 10 Hz, even where it wraps
    assert np.any(np.abs(np.diff(yaw)) > 6.0)  # it does wrap in this flight


def test_unwrap_sample_by_sample_equals_whole_array() -> None:
    raw = wrap_pi(np.linspace(0.0, 20.0, 301))
    whole = unwrap_continue(raw, None, 0.0)
    prev_raw, prev = float(raw[0]), float(raw[0])
    seq = [prev]
    for x in raw[1:]:
        prev = float(unwrap_continue(np.array([x]), prev_raw, prev)[0])
        prev_raw = float(x)
        seq.append(prev)
    assert np.array_equal(whole, np.array(seq))
    assert np.allclose(whole, np.linspace(0.0, 20.0, 301))


def test_pwm_fallback_when_rpm_is_zero_or_absent_or_incomplete() -> None:
    for kw, why in (
        ({"rpm_zero": True}, "0 throughout"),
        ({"rpm": False}, "no ESC telemetry"),
        ({"esc_missing": 3}, "esc3"),
    ):
        tl = build_timeline(hexa_log(**kw))
        assert tl.rotor_channel == "pwm", kw
        assert tl.rotor_sources == tuple(("motors", f"c{i}") for i in range(1, 7))
        warning = next(w for w in tl.warnings if w.startswith(NO_RPM_WARNING))
        assert why in warning
        rotors = tl.segments[0].states[2:-2, 12:]  # inside the take-off and landing steps
        assert np.all((rotors > 1400) & (rotors < 1700))


def test_forced_channel() -> None:
    tl = build_timeline(hexa_log(), PipelineConfig(rotor_channel="pwm"))
    assert tl.rotor_channel == "pwm" and not any(NO_RPM_WARNING in w for w in tl.warnings)
    with pytest.raises(MissingDataError, match="rpm"):
        build_timeline(hexa_log(rpm_zero=True), PipelineConfig(rotor_channel="rpm"))


def test_quad_has_four_rotor_channels() -> None:
    log = to_logdata(synthetic_samples(rotors=4), QUAD_PARAMS)
    tl = build_timeline(log)
    assert tl.rotor_count == 4 and tl.segments[0].states.shape[1] == 16
    assert tl.feature_names[-1] == "rotor4"


def test_gap_splits_and_short_gap_is_bridged() -> None:
    tl = build_timeline(hexa_log(ekf_gap=(20.0, 21.6)))
    assert len(tl.segments) == 2
    assert tl.segments[0].t_s[-1] < 20.0 and tl.segments[1].t_s[0] > 21.5
    assert any("gap" in w for w in tl.warnings)
    tl = build_timeline(hexa_log(ekf_gap=(20.0, 20.5)))
    assert len(tl.segments) == 1
    tl = build_timeline(hexa_log(ekf_gap=(20.0, 20.5)), PipelineConfig(max_gap_s=0.3))
    assert len(tl.segments) == 2


def test_disarmed_part_is_cut_and_log_start_armed_rule() -> None:
    tl = build_timeline(hexa_log())
    assert tl.armed_at_start is False
    # no arming events and LOG_DISARMED=0: the log is armed throughout (ArduPilot logs then)
    tl2 = build_timeline(hexa_log(armed_events=False))
    assert tl2.armed_at_start is True and any("no arming events" in w for w in tl2.warnings)
    assert len(tl2.segments) == 1
    log = hexa_log(armed_events=False)
    log.params["LOG_DISARMED"] = 1.0
    assert build_timeline(log).segments == []


def test_nan_and_backwards_samples_are_dropped_and_counted() -> None:
    tl = build_timeline(hexa_log(nan_at=(12.0, 13.0), backwards_at=(15.0,)))
    assert tl.dropped["nan"] == 2
    assert tl.dropped["duplicate"] == 1 and tl.dropped["out_of_order"] == 1
    assert len(tl.segments) == 1
    assert np.all(np.isfinite(tl.segments[0].states))
    assert any("dropped samples" in w for w in tl.warnings)


def test_clean_stream_rule() -> None:
    t = np.array([0.0, 1.0, 0.5, 1.0, 2.0, np.nan, 3.0])
    v = np.array([[0.0], [1.0], [2.0], [3.0], [np.nan], [5.0], [6.0]])
    dropped: dict[str, int] = {}
    t2, v2 = clean_stream(t, v, dropped)
    assert t2.tolist() == [0.0, 1.0, 3.0] and v2[:, 0].tolist() == [0.0, 1.0, 6.0]
    assert dropped == {"nan": 2, "duplicate": 1, "out_of_order": 1}


@pytest.mark.parametrize(
    ("drop", "match"),
    [("ekf", "EKF"), ("attitude", "attitude"), ("rates", "rates")],
)
def test_missing_required_stream(drop: str, match: str) -> None:
    log = hexa_log()
    del log.streams[drop]
    with pytest.raises(MissingDataError, match=match):
        build_timeline(log)


def test_no_rotor_data() -> None:
    log = hexa_log(rpm=False)
    del log.streams["motors"]
    with pytest.raises(MissingDataError, match="rotor"):
        build_timeline(log)


def test_truncated_log_warns() -> None:
    log = hexa_log()
    log.truncated = True
    assert any("truncated" in w for w in build_timeline(log).warnings)


def test_config_takes_numpy_scalars_as_plain_numbers() -> None:
    cfg = PipelineConfig(rate_hz=np.float64(20.0), window=np.int64(50))  # type: ignore[arg-type]
    assert type(cfg.rate_hz) is float and type(cfg.window) is int
    assert (cfg.rate_hz, cfg.window) == (20.0, 50)


def test_frame_from_heartbeat_when_a_telemetry_log_has_no_parameters() -> None:
    samples = synthetic_samples(duration_s=20.0)
    samples.append(Sample("vehicle", 0.5, {"mav_type": 13.0}))  # MAV_TYPE_HEXAROTOR
    log = to_logdata(samples, params={})
    tl = build_timeline(log)
    assert tl.frame.name == "hexa-x" and tl.rotor_count == 6
    assert any("HEARTBEAT" in w for w in tl.warnings)
    log.streams["vehicle"].values["mav_type"][:] = 14.0  # octorotor: not supported
    with pytest.raises(FrameError):
        build_timeline(log)
    del log.streams["vehicle"]
    with pytest.raises(FrameError, match="FRAME_CLASS"):
        build_timeline(log)


def test_wrap_pi_inplace_is_wrap_pi_bit_for_bit() -> None:
    """The windows' fast in-place wrap (masked adds in its range, remainder outside) gives the
    very floats of ``wrap_pi``, signed zeros and the ends of the range included."""
    rng = np.random.default_rng(3)
    two_pi = 2.0 * math.pi
    edges = [0.0, -0.0, math.pi, -math.pi, two_pi, -two_pi, 3.0 * math.pi, 1e-300, -1e-300]
    edges += [float(np.nextafter(e, d)) for e in (math.pi, -math.pi, 3 * math.pi) for d in (-9, 9)]
    cases = [
        rng.uniform(-math.pi, math.pi, 5000) - rng.uniform(-math.pi, math.pi, 5000),
        np.array(edges),
        rng.uniform(-60.0, 60.0, 500),  # outside the fast range: remainder
        np.zeros(0),
    ]
    for x in cases:
        fast = x.copy()
        wrap_pi_inplace(fast)
        assert np.array_equal(fast.view(np.int64), wrap_pi(x).view(np.int64))


def test_unmapped_motors_names_motors_on_no_output_channel() -> None:
    from monitor.pipeline.frames import FRAMES
    from monitor.pipeline.timeline import unmapped_motors

    hexa = FRAMES["hexa-x"]
    params = {f"SERVO{k}_FUNCTION": 32.0 + k for k in range(1, 7)}
    assert unmapped_motors(hexa, params) == ()
    assert unmapped_motors(hexa, {}) == ()  # no parameters: outputs 1..6 assumed
    params["SERVO1_FUNCTION"] = 1.0  # passthrough: motor 1 is not driven by the mixer
    params["SERVO4_FUNCTION"] = 1.0
    assert unmapped_motors(hexa, params) == (1, 4)
    params["SERVO9_FUNCTION"] = 33.0  # motor 1 moved to output 9: driven again
    assert unmapped_motors(hexa, params) == (4,)
