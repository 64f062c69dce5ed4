"""Two paths, one result: the same log through the batch path (build_timeline + windows) and the
streaming path (StreamingPipeline, sample by sample) gives the same windows, every one of them."""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import pytest
from _helpers import QUAD_PARAMS, flight_profile, synthetic_samples, to_logdata

from monitor.logs.logdata import LogData, Sample
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.timeline import build_timeline
from monitor.pipeline.window import StreamingPipeline, Windows, windows

SMALL = PipelineConfig(window=30)


def stream_windows(
    pipe: StreamingPipeline, samples: Iterable[Sample]
) -> tuple[np.ndarray, np.ndarray]:
    xs, ends = [], []
    for s in samples:
        for back in reversed(range(pipe.push(s))):
            w = pipe.window(back)
            if w is not None:
                xs.append(w)
                ends.append(pipe.window_end_t_s(back))
    x = np.stack(xs) if xs else np.zeros((0, pipe.cfg.window, len(pipe.feature_names)))
    return x, np.array(ends, dtype=np.float64)


def assert_identical(log: LogData, samples: Iterable[Sample], cfg: PipelineConfig) -> Windows:
    tl = build_timeline(log, cfg)
    batch = windows(tl, cfg)
    x, t_end = stream_windows(StreamingPipeline.from_timeline(tl, cfg), samples)
    assert len(batch) > 0
    assert x.shape == batch.x.shape, (x.shape, batch.x.shape)
    assert np.array_equal(t_end, batch.t_end_s)
    np.testing.assert_allclose(x, batch.x, rtol=0, atol=1e-6)
    return batch


@pytest.mark.parametrize(
    "variant",
    [
        {},
        {"rpm_zero": True},
        {"ekf_gap": (20.0, 21.6)},
        {"ekf_gap": (15.0, 19.0)},  # long silence: the streaming path's stale-stream rule
        {"nan_at": (12.0, 25.5), "backwards_at": (14.0, 30.0)},
        {"armed_events": False},
        {"esc_missing": 4},
    ],
    ids=["rpm", "pwm", "gap", "long-gap", "bad-samples", "no-arming-events", "missing-esc"],
)
def test_synthetic_hexa_both_paths_identical(variant: dict[str, object]) -> None:
    samples = synthetic_samples(duration_s=45.0, **variant)  # type: ignore[arg-type]
    batch = assert_identical(to_logdata(samples), samples, SMALL)
    if "ekf_gap" in variant:
        assert len(set(batch.segment.tolist())) == 2


def test_synthetic_quad_both_paths_identical() -> None:
    samples = synthetic_samples(rotors=4, duration_s=30.0)
    assert_identical(to_logdata(samples, QUAD_PARAMS), samples, SMALL)


def test_default_window_length_identical() -> None:
    samples = synthetic_samples(duration_s=30.0)
    batch = assert_identical(to_logdata(samples), samples, PipelineConfig())
    assert batch.x.shape[1:] == (100, 18)


REAL = [
    "hexax_rrc_sitl_m1m4_fail.bin",  # SITL HEXA/CW_X, motor outputs (RPM 0), two motors lost
    "hexaplus_rrc_sitl_m3_fail_crash.bin",  # SITL HEXA/PLUS, crash
    "quad_rrc_real_goodprop_hover_1.bin",  # real quad, AC 4.1, XKF1 with two cores
    "quad_discuss_real_ac346_nkf1_0039.bin",  # real quad, AC 3.4, NKF1
]


@pytest.mark.parametrize("name", REAL)
def test_real_log_both_paths_identical(real_logs_dir: Path, name: str) -> None:
    from monitor.logs.readers import iter_log_samples, load_log

    path = real_logs_dir / name
    cfg = PipelineConfig()
    batch = assert_identical(load_log(path), iter_log_samples(path), cfg)
    assert len(batch) > 100


@pytest.mark.parametrize("seed", [2, 3, 4, 5])
def test_live_like_jitter_between_streams_changes_nothing(seed: int) -> None:
    """A live link delivers streams slightly out of step (each stream still in order): the
    streaming path waits for every stream's bracket, and its rule for silent streams allows
    max_gap_s of disorder, so the windows stay the batch path's, gap included."""
    samples = synthetic_samples(duration_s=40.0, ekf_gap=(20.0, 21.6))
    rng = np.random.default_rng(seed)
    delay = {name: rng.uniform(0.0, 0.25) for name in sorted({s.stream for s in samples})}
    keyed = [(s.t_s + delay[s.stream] + rng.uniform(0.0, 0.02), i) for i, s in enumerate(samples)]
    order = [samples[i] for _, i in sorted(keyed)]
    # keep each stream's own order (a link never reorders one stream)
    by_stream: dict[str, list[Sample]] = {}
    for s in samples:
        by_stream.setdefault(s.stream, []).append(s)
    cursor = {k: iter(v) for k, v in by_stream.items()}
    arrival = [next(cursor[s.stream]) for s in order]
    assert arrival != samples  # the order did change
    assert_identical(to_logdata(samples), arrival, SMALL)


def write_tlog(path: Path, duration_s: float = 30.0, esc: bool = True) -> Path:
    """A telemetry log as a companion computer sees a hexacopter: HEARTBEAT (1 Hz, armed bit),
    ATTITUDE, LOCAL_POSITION_NED, SERVO_OUTPUT_RAW and ESC_TELEMETRY_1_TO_4 / 5_TO_8 (10 Hz)."""
    from pymavlink.dialects.v20 import ardupilotmega as mavlink

    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    out = bytearray()

    def put(t: float, msg: object) -> None:
        out.extend(struct.pack(">Q", int(1.7e15 + t * 1e6)))
        out.extend(msg.pack(mav))  # type: ignore[attr-defined]

    for k in range(int(duration_s * 10)):
        t = k / 10.0
        f = flight_profile(t, duration_s)
        ms = int(t * 1000) + 1000
        if k % 10 == 0:
            armed = 128 if 2.0 <= t <= duration_s - 1.5 else 0
            put(t, mavlink.MAVLink_heartbeat_message(13, 3, 1 | armed, 4, 4, 3))
        put(
            t,
            mavlink.MAVLink_attitude_message(
                ms, f["roll"], f["pitch"], f["yaw"], f["p"], f["q"], f["r"]
            ),
        )
        put(
            t + 0.01,
            mavlink.MAVLink_local_position_ned_message(
                ms + 10, f["pn"], f["pe"], f["pd"], f["vn"], f["ve"], f["vd"]
            ),
        )
        pwm = [int(1000 + f["spin"] * (550 + 20 * math.sin(0.3 * t + i))) for i in range(1, 17)]
        put(t + 0.02, mavlink.MAVLink_servo_output_raw_message((ms + 20) * 1000, 0, *pwm))
        if esc:
            rpm = [int(f["spin"] * (5200 + 150 * math.sin(0.3 * t + i))) for i in range(1, 9)]
            z = [0, 0, 0, 0]
            put(t + 0.03, mavlink.MAVLink_esc_telemetry_1_to_4_message(z, z, z, z, rpm[:4], z))
            put(t + 0.03, mavlink.MAVLink_esc_telemetry_5_to_8_message(z, z, z, z, rpm[4:], z))
    path.write_bytes(bytes(out))
    return path


@pytest.mark.parametrize("esc", [True, False], ids=["rpm", "pwm"])
def test_tlog_live_messages_both_paths_identical(tmp_path: Path, esc: bool) -> None:
    """The live message set (what the daemon gets) through load_log and iter_log_samples."""
    from monitor.logs.readers import iter_log_samples, load_log

    path = write_tlog(tmp_path / "flight.tlog", esc=esc)
    log = load_log(path)
    tl = build_timeline(log, SMALL)
    assert tl.frame.name == "hexa-x" and tl.rotor_channel == ("rpm" if esc else "pwm")
    batch = assert_identical(log, iter_log_samples(path), SMALL)
    assert len(batch) > 100
