"""Every real log in ../shared/data/real_logs through the pipeline (read in place, never copied).

Expected values come from ../shared/data/real_logs/SOURCES.md: frames, durations, logging rates
(ATT, RATE, RCOU 10 Hz; XKF1 20 Hz = 2 cores x 10 Hz; NKF1 10 Hz; SITL ESC about 10 Hz per
instance, RPM always 0) and the faults (which output drops, and when).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _helpers import LOGS

from monitor.logs.logdata import LogData
from monitor.model.calibrate import spin_component
from monitor.pipeline.config import PipelineConfig
from monitor.pipeline.frames import Frame
from monitor.pipeline.timeline import NO_RPM_WARNING, Timeline, build_timeline
from monitor.pipeline.window import windows

_CACHE: dict[str, tuple[LogData, Timeline]] = {}


def _load(real_logs_dir: Path, name: str) -> tuple[LogData, Timeline]:
    if name not in _CACHE:
        from monitor.logs.readers import load_log

        log = load_log(real_logs_dir / name)
        _CACHE[name] = (log, build_timeline(log, PipelineConfig()))
    return _CACHE[name]


def test_folder_holds_the_twelve_logs(real_logs_dir: Path) -> None:
    assert sorted(p.name for p in real_logs_dir.glob("*.bin")) == sorted(LOGS)


@pytest.mark.parametrize("name", sorted(LOGS))
def test_real_log_frame_rotors_channel_rates(real_logs_dir: Path, name: str) -> None:
    exp = LOGS[name]
    log, tl = _load(real_logs_dir, name)
    assert log.firmware.startswith(("ArduCopter V", "APM:Copter V"))
    assert (tl.frame.name, tl.frame.frame_class, tl.frame.frame_type) == (
        exp.frame,
        exp.frame_class,
        exp.frame_type,
    )
    rotors = 6 if exp.frame.startswith("hexa") else 4
    assert tl.rotor_count == rotors and len(tl.feature_names) == 12 + rotors
    assert tl.segments and tl.segments[0].states.shape[1] == 12 + rotors
    # none of the real logs has ESC rpm: all fall back to the motor outputs, and say so
    assert tl.rotor_channel == "pwm"
    assert any(w.startswith(NO_RPM_WARNING) for w in tl.warnings)
    # canonical streams at the logging rates of SOURCES.md (primary EKF core only: 10 Hz)
    for stream in ("attitude", "rates", "ekf", "motors"):
        assert 8.5 <= tl.stream_rates_hz[stream] <= 10.5, (stream, tl.stream_rates_hz)
    raw = log.message_rates_hz
    for msg in ("ATT", "RATE", "RCOU"):
        assert 8.5 <= raw[msg] <= 10.5, (msg, raw[msg])
    if exp.ekf_raw == "XKF1":
        assert 17.0 <= raw["XKF1"] <= 21.0  # two EKF3 cores
    else:
        assert 8.5 <= raw["NKF1"] <= 10.5 and "XKF1" not in raw
    # flight duration: a good part of the log, never more than it
    assert 0.35 * exp.duration_s <= tl.flight_s <= exp.duration_s + 1.0, tl.flight_s
    w = windows(tl, PipelineConfig())
    assert len(w) > 0 and np.all(np.isfinite(w.x))
    states = np.concatenate([s.states for s in tl.segments])
    assert np.all(np.isfinite(states))
    rotor_cols = states[:, 12:]
    assert np.all((rotor_cols >= 900) & (rotor_cols <= 2100))  # microseconds


@pytest.mark.parametrize("name", [n for n in LOGS if "sitl" in n])
def test_sitl_hexa_rpm_is_zero_so_motor_outputs(real_logs_dir: Path, name: str) -> None:
    log, tl = _load(real_logs_dir, name)
    escs = [f"esc{i}" for i in range(1, 7)]
    assert all(e in log.streams for e in escs)  # six ESC instances are logged ...
    for e in escs:
        assert 8.5 <= tl.stream_rates_hz[e] <= 10.5
        assert np.all(log.streams[e].values["rpm"] == 0)  # ... with RPM 0 throughout
    warning = next(w for w in tl.warnings if w.startswith(NO_RPM_WARNING))
    assert "0 throughout" in warning
    assert tl.rotor_sources == tuple(("motors", f"c{i}") for i in range(1, 7))


# The injected faults: the output held at 1000 us after ~18-21 s is the lost motor; the mixer
# then idles the motor opposite it (spin_min, 1150 us) and the other four carry the vehicle.
SITL_FAULTS = {
    "hexax_rrc_sitl_m1_fail_crash.bin": ({1}, 19.0, 30.0),
    "hexax_rrc_sitl_m1m4_fail.bin": ({1, 4}, 22.0, 34.0),
    "hexaplus_rrc_sitl_m3_fail_crash.bin": ({3}, 18.0, 26.0),
}


def _opposite(frame: Frame, motor: int) -> int:
    m = frame.motors[[x.number for x in frame.motors].index(motor)]
    return next(x.number for x in frame.motors if (x.roll, x.pitch) == (-m.roll, -m.pitch))


@pytest.mark.parametrize("name", sorted(SITL_FAULTS))
def test_sitl_lost_motor_shows_on_its_rotor_channel(real_logs_dir: Path, name: str) -> None:
    """The rotor channels follow the log's own motor numbering (FRAME_TYPE and SERVOn_FUNCTION):
    the lost motor is the right column, and the idled one is its opposite in that frame."""
    lost, t_a, t_b = SITL_FAULTS[name]
    _, tl = _load(real_logs_dir, name)
    t = np.concatenate([s.t_s for s in tl.segments])
    states = np.concatenate([s.states for s in tl.segments])
    after = np.median(states[(t > t_a) & (t < t_b), 12:], axis=0)
    before = np.median(states[(t > 8.0) & (t < 16.0), 12:], axis=0)
    assert np.all(before > 1400)  # all healthy before the fault
    idled = {_opposite(tl.frame, m) for m in lost} - lost
    for m in range(1, 7):
        if m in lost:
            assert after[m - 1] < 1050, (m, after)
        elif m in idled:
            assert 1100 < after[m - 1] < 1300, (m, after)
        else:
            assert after[m - 1] > 1600, (m, after)


def test_quad_25mm_cut_rotor_works_harder(real_logs_dir: Path) -> None:
    """SOURCES.md: with the 25 mm cut, motor 1 hovers 60-85 us above the mean of the four."""
    _, tl = _load(real_logs_dir, "quad_rrc_real_propcut25mm_hover_1.bin")
    rotors = np.concatenate([s.states for s in tl.segments])[:, 12:]
    excess = rotors.mean(axis=0) - rotors.mean()
    assert int(np.argmax(excess)) == 0 and excess[0] > 40.0


# The rrc quad's propeller cuts against its good-propeller hover flight, through
# `fdi-monitor calibrate`'s code. The authors do not say which propeller was cut; the calibrated
# shares point at motor 4 for 5 and 10 mm and motor 1 for 20 and 25 mm (SOURCES.md's guess from
# the raw outputs: motor 1 for 20 and 25 mm, perhaps motor 4 for 10 mm, nothing clear at 5 mm).
RRC_CUTS = {
    "quad_rrc_real_propcut05mm_hover_1.bin": 4,
    "quad_rrc_real_propcut10mm_hover_1.bin": 4,
    "quad_rrc_real_propcut20mm_straight_1.bin": 1,
    "quad_rrc_real_propcut25mm_hover_1.bin": 1,
}


def _deviation(real_logs_dir: Path, name: str) -> tuple[np.ndarray, np.ndarray]:
    """(the log's motor-output log shares less the good-prop hover flight's, percent; the motors'
    rotation, +1 CCW / -1 CW)."""
    from monitor.model.calibrate import calibrate_logs

    base = calibrate_logs([real_logs_dir / "quad_rrc_real_goodprop_hover_1.bin"])
    cal = calibrate_logs([real_logs_dir / name])
    rotation = np.array([m.rotation for m in _load(real_logs_dir, name)[1].frame.motors])
    return 100.0 * np.log(np.asarray(cal.share) / np.asarray(base.share)), rotation


@pytest.mark.parametrize("name", sorted(RRC_CUTS))
def test_quad_cut_propeller_against_its_healthy_baseline(real_logs_dir: Path, name: str) -> None:
    """The cut motor's share rises by 10-12 % of effort over the healthy flight's, and the spin
    component (the deviation summed with each motor's rotation) has that motor's sign: a blade
    cut costs more torque than thrust, and the controller answers with a yaw demand, which a CG
    shift (on a quad-X each diagonal spins one way) does not make."""
    dev, rotation = _deviation(real_logs_dir, name)
    motor = RRC_CUTS[name]
    assert int(np.argmax(dev)) + 1 == motor, dev
    assert 8.0 < dev[motor - 1] < 15.0, dev
    spin = spin_component(dev, rotation)  # on a quad, sum(rotation * dev) / 2
    assert np.sign(spin) == rotation[motor - 1] and abs(spin) > 3.0, (spin, dev)


def test_quad_healthy_flights_against_each_other(real_logs_dir: Path) -> None:
    dev, rotation = _deviation(real_logs_dir, "quad_rrc_real_goodprop_straight_1.bin")
    assert np.abs(dev).max() < 3.0, dev  # the flight-to-flight trim of a healthy vehicle
    assert abs(spin_component(dev, rotation)) < 1.5, dev


def test_old_logs_without_servo_functions_and_start_armed(real_logs_dir: Path) -> None:
    _, tl = _load(real_logs_dir, "quad_discuss_real_ac344_nkf1_0036.bin")
    assert any("no SERVOn_FUNCTION" in w for w in tl.warnings)
    assert tl.armed_at_start is False  # this log has its arming event (EV 10)
    _, tl = _load(real_logs_dir, "hexax_rrc_sitl_m1_fail_crash.bin")
    assert tl.armed_at_start is True  # no arming event at all, LOG_DISARMED=0
