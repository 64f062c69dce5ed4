"""monitor.pipeline.window: relative windows, batch windows and the streaming pipeline's own behaviour
(identity with the batch path is test_streaming_identity.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from _helpers import HEXA_PARAMS, hexa_log, synthetic_samples, to_logdata

from monitor.errors import ConfigError
from monitor.logs.logdata import Sample
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import FRAMES
from monitor.pipeline.timeline import build_timeline
from monitor.pipeline.window import StreamingPipeline, relative_windows, windows

SMALL = PipelineConfig(window=20)


def test_relative_windows_position_and_yaw() -> None:
    x = np.zeros((2, 5, 18))
    x[:, :, 0] = np.arange(5) + 100.0  # pn
    x[:, :, 2] = -30.0  # pd
    x[:, :, 5] = [3.0, 3.1, -3.1, -3.0, 2.9]  # yaw crossing +-pi
    x[:, :, 12] = 1500.0  # rotor channels untouched
    out = relative_windows(x)
    assert out.dtype == np.float32 and out.shape == x.shape
    assert np.allclose(out[0, :, 0], np.arange(5))
    assert np.allclose(out[0, :, 2], 0.0)
    expected_yaw = [0.0, 0.1, 2 * math.pi - 6.1, 2 * math.pi - 6.0, -0.1]
    assert np.allclose(out[0, :, 5], expected_yaw, atol=1e-6)
    assert np.all(np.abs(out[..., 5]) <= math.pi)
    assert np.allclose(out[:, :, 12], 1500.0)
    assert np.array_equal(x[0, :, 0], np.arange(5) + 100.0)  # input not modified


def test_batch_windows_count_stride_and_times() -> None:
    tl = build_timeline(hexa_log(ekf_gap=(20.0, 21.6)))
    n = [len(s) for s in tl.segments]
    for stride in (1, 3, 7):
        cfg = PipelineConfig(window=20, stride=stride)
        w = windows(tl, cfg)
        expected = sum((k - 20) // stride + 1 for k in n if k >= 20)
        assert len(w) == expected and w.x.shape == (expected, 20, 18)
        assert w.x.dtype == np.float32
        assert set(w.segment.tolist()) == {0, 1}
        seg0 = tl.segments[0]
        assert np.array_equal(w.t_end_s[: (n[0] - 20) // stride + 1], seg0.t_s[19::stride])
        # the first window is the segment's first 20 states, made relative
        first = seg0.states[:20]
        assert np.allclose(w.x[0, :, 3:5], first[:, 3:5], atol=1e-6)
        assert np.allclose(w.x[0, :, :3], first[:, :3] - first[0, :3], atol=1e-5)
        assert np.allclose(w.x[:, 0, [0, 1, 2, 5]], 0.0)


def test_windows_rate_mismatch_and_empty() -> None:
    tl = build_timeline(hexa_log())
    with pytest.raises(ConfigError, match="rate_hz"):
        windows(tl, PipelineConfig(rate_hz=20.0))
    w = windows(tl, PipelineConfig(window=1000))
    assert len(w) == 0 and w.x.shape == (0, 1000, 18)


def _feed(pipe: StreamingPipeline, samples: list[Sample]) -> list[int]:
    return [pipe.push(s) for s in samples]


def test_streaming_fills_then_gives_windows() -> None:
    samples = synthetic_samples()
    pipe = StreamingPipeline(FRAMES["hexa-x"], "rpm", SMALL, params=HEXA_PARAMS)
    assert pipe.window() is None and pipe.states_available == 0
    seen_full = False
    for s in samples:
        pipe.push(s)
        if pipe.states_available >= 20:
            w = pipe.window()
            assert w is not None and w.shape == (20, 18) and w.dtype == np.float32
            assert np.allclose(w[0, [0, 1, 2, 5]], 0.0)
            seen_full = True
        else:
            assert pipe.window() is None
    assert seen_full
    assert pipe.states_total > 300
    # after landing and disarming the ring buffer is empty again
    assert pipe.states_available == 0 and pipe.reason in ("disarmed", "rotors stopped", "gap")


def test_streaming_gap_resets_and_stale_streams() -> None:
    samples = synthetic_samples(ekf_gap=(20.0, 23.0))
    pipe = StreamingPipeline(FRAMES["hexa-x"], "rpm", SMALL, params=HEXA_PARAMS)
    stale_seen = False
    for s in samples:
        pipe.push(s)
        if 21.1 < s.t_s < 22.9:
            assert pipe.stale_streams() == ("ekf",)  # silent for more than max_gap_s: say so
            stale_seen = True
        if 22.1 < s.t_s < 22.9:
            # and once past the horizon for late samples (another max_gap_s), it is a gap
            assert pipe.states_available == 0 and pipe.reason == "gap"
        if 15.0 < s.t_s < 19.9:
            assert pipe.stale_streams() == () and pipe.reason == "ok"
    assert stale_seen


def test_streaming_missing_stream_bounded_and_stale() -> None:
    """No ESC telemetry at all on an rpm pipeline: no state, bounded buffers, esc* stale."""
    samples = [s for s in synthetic_samples() if not s.stream.startswith("esc")]
    pipe = StreamingPipeline(FRAMES["hexa-x"], "rpm", SMALL, params=HEXA_PARAMS)
    assert sum(_feed(pipe, samples)) == 0
    assert pipe.states_total == 0
    assert set(pipe.stale_streams()) == {f"esc{i}" for i in range(1, 7)}
    # memory stays bounded: about 2 max_gap_s of samples per stream (10 Hz here)
    assert all(len(b.t) <= 24 for b in pipe._buffers.values())


def test_streaming_without_ekf_stays_bounded() -> None:
    samples = [s for s in synthetic_samples() if s.stream != "ekf"]
    pipe = StreamingPipeline(FRAMES["hexa-x"], "pwm", SMALL, params=HEXA_PARAMS)
    assert sum(_feed(pipe, samples)) == 0
    assert "ekf" in pipe.stale_streams()
    assert all(len(b.t) <= 13 for b in pipe._buffers.values())  # about max_gap_s of samples


def test_streaming_counts_bad_samples() -> None:
    pipe = StreamingPipeline(FRAMES["hexa-x"], "pwm", SMALL, params=HEXA_PARAMS)
    att = {"roll": 0.0, "pitch": 0.0, "yaw": 0.0}
    assert pipe.push(Sample("attitude", 1.0, att)) == 0
    pipe.push(Sample("attitude", 1.0, att))  # duplicate
    pipe.push(Sample("attitude", 0.5, att))  # time going backwards
    pipe.push(Sample("attitude", 1.1, att | {"yaw": math.nan}))
    pipe.push(Sample("attitude", math.inf, att))
    pipe.push(Sample("attitude", 1.2, {"roll": 0.0}))  # missing fields
    pipe.push(Sample("battery", 1.3, {"voltage_v": 12.0}))  # not used by the state
    pipe.push(Sample("esc1", 1.3, {"rpm": 100.0}))  # not used by a pwm pipeline
    assert pipe.dropped == {"nan": 2, "missing_field": 1, "duplicate": 1, "out_of_order": 1}
    assert pipe.ignored == 2
    assert pipe.push(Sample("attitude", 1.2, att)) == 0  # still accepted afterwards
    assert pipe.now_t_s == 1.2


def test_streaming_reset_accepts_time_starting_again() -> None:
    samples = synthetic_samples(duration_s=20.0)
    pipe = StreamingPipeline(FRAMES["hexa-x"], "rpm", SMALL, params=HEXA_PARAMS)
    _feed(pipe, samples[: len(samples) // 2])
    assert pipe.states_available > 0
    pipe.reset()
    assert pipe.states_available == 0 and pipe.now_t_s is None and pipe.reason == "waiting"
    assert sum(_feed(pipe, samples)) > 0  # the same times again, after a reboot


def test_window_back_gives_older_windows() -> None:
    samples = [s for s in synthetic_samples() if s.t_s < 15.0]  # stop in flight
    pipe = StreamingPipeline(FRAMES["hexa-x"], "rpm", SMALL, params=HEXA_PARAMS)
    history: list[np.ndarray] = []
    for s in samples:
        for j in reversed(range(pipe.push(s))):
            w = pipe.window(j)
            if w is not None:
                history.append(w)
    assert len(history) > 10
    assert np.array_equal(pipe.window(0), history[-1])
    assert np.array_equal(pipe.window(3), history[-4])
    assert pipe.window(-1) is None and pipe.window(10_000) is None
    end0, end3 = pipe.window_end_t_s(0), pipe.window_end_t_s(3)
    assert end0 is not None and end3 is not None and math.isclose(end0 - end3, 0.3)
    assert pipe.last_state_t_s == end0


def test_streaming_constructor_checks() -> None:
    with pytest.raises(ConfigError):
        StreamingPipeline(FRAMES["hexa-x"], "esc", SMALL)  # type: ignore[arg-type]
    with pytest.raises(ConfigError):
        StreamingPipeline(FRAMES["hexa-x"], "pwm", SMALL, sources=(("motors", "c1"),))
    pipe = StreamingPipeline(FRAMES["quad-x"], "pwm", SMALL)
    assert pipe.feature_names[-1] == "rotor4" and len(pipe.feature_names) == 16


def test_for_log_matches_build_timeline_choices() -> None:
    log = to_logdata(synthetic_samples(rpm_zero=True))
    pipe = StreamingPipeline.for_log(log, SMALL)
    tl = build_timeline(log, SMALL)
    assert pipe.rotor_channel == tl.rotor_channel == "pwm"
    assert pipe.frame == tl.frame


def test_windows_in_chunks_equal_whole(monkeypatch: pytest.MonkeyPatch) -> None:
    import monitor.pipeline.window as mw

    tl = build_timeline(hexa_log())
    whole = windows(tl, SMALL)
    monkeypatch.setattr(mw, "_CHUNK", 7)
    chunked = windows(tl, SMALL)
    assert len(whole) > 7 * 10
    assert np.array_equal(whole.x, chunked.x) and np.array_equal(whole.t_end_s, chunked.t_end_s)
