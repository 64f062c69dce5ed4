"""Tiny real DataFlash logs for the training tests, written with ``sitl.dflog`` from a kinematic
fake flight (no physics: hover with noise, a damaged rotor spins faster after its onset), so the
tests exercise the real reader, timeline and window code in a few seconds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from sitl.dflog import write_log
from sitl.labels import label_path, make_label, write_label
from sitl.trace import FlightTrace
from training.train import TrainConfig

RATE_HZ = 20.0


def fake_trace(
    seed: int,
    duration_s: float = 24.0,
    fault: tuple[int, float, float] | None = None,  # (rotor, severity, onset_s)
    spread: tuple[float, ...] = (1.0,) * 6,
    response: float = 0.0,
) -> FlightTrace:
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, duration_s, 1.0 / RATE_HZ)
    n, r = len(t), 6
    walk = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0)
    euler = rng.normal(0, 0.01, (n, 3)) + np.array([0.0, 0.0, 0.3])
    rates = rng.normal(0, 0.02, (n, 3))
    vel = rng.normal(0, 0.05, (n, 3))
    level = 5200.0 * (1 + 0.03 * np.sin(t / 3.0 + seed))
    rpm = level[:, None] * np.asarray(spread)[None, :] * (1 + rng.normal(0, 0.002, (n, r)))
    if fault is not None:
        rotor, sev, onset = fault
        # ``response``: the damaged rotor's response grows by this times its log share
        log_share = np.log(spread) - np.mean(np.log(spread))
        rpm[t >= onset, rotor - 1] *= 1 + 1.2 * sev * (1 + response * log_share[rotor - 1])
    pwm = 1000.0 + 500.0 * rpm / 5200.0
    two = np.stack([walk, walk + 0.01])
    return FlightTrace(
        frame="hexa-x",
        rate_hz=RATE_HZ,
        t_s=t,
        pos_ned_m=walk,
        vel_ned_mps=vel,
        euler_rad=euler,
        rates_body_radps=rates,
        ekf_pos_ned_m=two,
        ekf_vel_ned_mps=np.stack([vel, vel]),
        ekf_euler_rad=np.stack([euler, euler]),
        ekf_gyro_bias_radps=np.zeros((2, n, 3)),
        des_euler_rad=euler,
        des_rates_radps=rates,
        rates_meas_radps=rates,
        rate_out=np.zeros((n, 4)),
        gyro_radps=rates,
        accel_body_mps2=np.tile([0, 0, -9.8], (n, 1)),
        vibe_mps2=np.full((n, 3), 0.5),
        rotor_rpm=rpm,
        esc_rpm=np.round(rpm),
        pwm_us=pwm,
        battery_v=np.full(n, 15.8),
        battery_a=np.full(n, 12.0),
        battery_mah=np.linspace(0, 80, n),
        armed=np.ones(n, dtype=bool),
        params={"FRAME_CLASS": 2.0, "FRAME_TYPE": 1.0},
    )


def write_flight(
    folder: Path,
    name: str,
    seed: int,
    fault: tuple[int, float, float] | None = None,
    airframe: str = "0",
    spread: tuple[float, ...] = (1.0,) * 6,
    duration_s: float = 24.0,
    response: float = 0.0,
) -> Path:
    trace = fake_trace(seed, duration_s, fault, spread, response)
    return write_labelled(folder, name, trace, seed, fault, airframe, duration_s)


def write_labelled(
    folder: Path,
    name: str,
    trace: FlightTrace,
    seed: int,
    fault: tuple[int, float, float] | None = None,
    airframe: str = "0",
    duration_s: float = 24.0,
) -> Path:
    """``trace`` as ``folder/name.bin`` with its label (the fault, if any, as tip loss)."""
    path = folder / f"{name}.bin"
    write_log(trace, path)
    faults = (
        []
        if fault is None
        else [{"rotor": fault[0], "kind": "tip_loss", "severity": fault[1], "onset_s": fault[2]}]
    )
    label = make_label(
        frame="hexa-x",
        faults=faults,
        seed=seed,
        mission="hover",
        wind="calm",
        airframe={"id": airframe},
        duration_s=duration_s,
    )
    write_label(label_path(path), label)
    return path


def make_flights(folder: Path, n: int = 12, seed: int = 0) -> Path:
    """``n`` flights: every third healthy, the others one rotor damaged 2-15 %, onset mid-flight
    or at the start."""
    folder.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    for i in range(n):
        fault = None
        if i % 3:
            fault = (
                int(rng.integers(1, 7)),
                float(rng.uniform(0.02, 0.15)),
                float(rng.choice([0.0, 12.0])),
            )
        write_flight(folder, f"flight{i:03d}", seed * 1000 + i, fault)
    return folder


def tiny_config(**kw: object) -> TrainConfig:
    """A one-epoch ``compact`` config on the test flights' split, with ``kw``."""
    base: dict[str, object] = dict(
        model="compact", epochs=1, stride=5, val_frac=0.2, test_frac=0.25, threads=1
    )
    return TrainConfig(**(base | kw))  # type: ignore[arg-type]


@pytest.fixture(scope="session")
def flights_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return make_flights(tmp_path_factory.mktemp("flights"), n=12)


def check_export_parity(run_dir: Path, onnx_path: Path, seed: int = 5) -> None:
    """The exported model (onnxruntime, ``monitor.model.infer``) gives the trained network's severities
    (torch, on the CPU) within 1e-5 on 20 random windows of raw states."""
    import torch

    from monitor.model.infer import Model
    from training.train import load_run

    model = Model.load(onnx_path)
    meta = model.meta
    x = np.random.default_rng(seed).normal(5200, 50, (20, 100, 18)).astype(np.float32)
    z = (x - np.asarray(meta.norm_offset, np.float32)) / np.asarray(meta.norm_scale, np.float32)
    with torch.no_grad():
        mean, _ = load_run(run_dir).model.eval()(torch.from_numpy(z))
    expect = np.clip(mean.numpy() * meta.output_scale, 0, 1)
    np.testing.assert_allclose(model.predict(x).severity, expect, atol=1e-5)


@pytest.fixture
def export_parity() -> object:
    return check_export_parity
