"""Sensors and the estimator, batched: IMU with noise, bias and vibration; VIBE; ESC RPM telemetry;
battery monitor; EKF-like outputs of two cores (truth plus correlated errors).

Noise is drawn by the simulator from each flight's own generator and passed in as standard normal
arrays, so one flight's values do not depend on the rest of the batch.
- IMU (sampled at the physics rate): white noise with a noise density (sigma = density sqrt(rate)),
  a constant bias per flight, and broadband motor vibration whose level grows with rotor speed
  squared; the imbalance forces of the physics add the rotor-synchronous part.
- VIBE: ArduPilot's calc_vibration_and_clipping: accel minus its 5 Hz low-pass, squared, 2 Hz
  low-pass, square root, per axis.
- EKF core errors: first-order Gauss-Markov processes, discretised exactly at the trace rate.
- ESC RPM: true speed with 0.3 % noise, quantised to 100 eRPM / pole pairs (DShot/BLHeli style).
"""

from __future__ import annotations

import math

import numpy as np

GYRO_NOISE_DENSITY = 2.5e-4  # rad/s/sqrt(Hz)
ACCEL_NOISE_DENSITY = 2.0e-3  # m/s^2/sqrt(Hz)
VIBRATION_MPS2 = 1.2  # broadband vibration sigma at hover rotor speed
GYRO_BIAS_RADPS = 0.002
ACCEL_BIAS_MPS2 = 0.05
POLE_PAIRS = 7
ESC_RPM_NOISE = 0.003
EKF_CORES = 2
EKF_SMOOTH_S = 0.5
# Gauss-Markov sigma and time constant of each EKF error: pos N/E, pos D, vel, roll/pitch, yaw, gyro bias
EKF_ERRORS = {
    "pos_ne": (0.10, 30.0),
    "pos_d": (0.15, 20.0),
    "vel": (0.03, 3.0),
    "tilt": (0.003, 10.0),
    "yaw": (0.01, 30.0),
    "gbias": (0.0005, 60.0),
}
PHYS_NOISE = 6
VIB_NOISE = 6  # more standard normals per physics step with frame vibration
ACCEL_FILTER_HZ = 20.0  # INS_ACCEL_FILTER
EKF_FAST_TAU_S = 0.1  # the fast velocity error's time constant


class Imu:
    def __init__(
        self,
        f: int,
        physics_hz: float,
        noise_scale: np.ndarray,
        gyro_bias: np.ndarray,
        accel_bias: np.ndarray,
        omega_hover: np.ndarray,
    ):
        rt = math.sqrt(physics_hz)
        self.sg = GYRO_NOISE_DENSITY * rt * noise_scale
        self.sa = ACCEL_NOISE_DENSITY * rt * noise_scale
        self.svib = VIBRATION_MPS2 * noise_scale / omega_hover**2
        self.gyro_bias, self.accel_bias = gyro_bias, accel_bias  # (3, F)
        self.gyro = np.zeros((3, f))
        self.accel = np.zeros((3, f))
        self.acc_floor = np.zeros((3, f))
        self.vibe_sq = np.zeros((3, f))
        dt = 1.0 / physics_hz
        self.a_floor = dt / (dt + 1 / (2 * math.pi * 5.0))
        self.a_vibe = dt / (dt + 1 / (2 * math.pi * 2.0))
        self.biquad = biquad_coeffs(physics_hz, ACCEL_FILTER_HZ)
        self.filter_accel = False  # report the INS_ACCEL_FILTER output (with frame vibration)
        self.accel_raw = self.accel
        self._x = np.zeros((2, 3, f))  # the filter's last two inputs and outputs
        self._y = np.zeros((2, 3, f))

    def sample(
        self,
        w: np.ndarray,
        sf: np.ndarray,
        mean_om2: np.ndarray,
        noise: np.ndarray,
        vib: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> None:
        """noise (6, F): gyro then accel standard normals; vib: the frame's gyro and accel
        vibration (``sitl.effects.FrameVibration``), added to the readings."""
        gyro = w + self.gyro_bias + self.sg * noise[:3]
        raw = sf + self.accel_bias + (self.sa + self.svib * mean_om2) * noise[3:6]
        if vib is not None:
            gyro += vib[0]
            raw += vib[1]
        self.gyro = gyro
        self.accel_raw = raw
        self.acc_floor += self.a_floor * (raw - self.acc_floor)
        d = raw - self.acc_floor
        self.vibe_sq += self.a_vibe * (d * d - self.vibe_sq)
        if self.filter_accel:
            b0, b1, b2, a1, a2 = self.biquad
            x, y = self._x, self._y
            out = b0 * raw + b1 * x[0] + b2 * x[1] - a1 * y[0] - a2 * y[1]
            x[1], x[0], y[1], y[0] = x[0], raw, y[0], out
            self.accel = out
        else:
            self.accel = raw

    @property
    def vibe(self) -> np.ndarray:
        return np.sqrt(self.vibe_sq)


def biquad_coeffs(sample_hz: float, cutoff_hz: float) -> tuple[float, ...]:
    """ArduPilot's LowPassFilter2p (DigitalBiquadFilter): b0, b1, b2, a1, a2."""
    ohm = math.tan(math.pi * cutoff_hz / sample_hz)
    c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
    b0 = ohm * ohm / c
    a1 = 2.0 * (ohm * ohm - 1.0) / c
    a2 = (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c
    return b0, 2.0 * b0, b0, a1, a2


class Ekf:
    """Errors of each core: pos (C, 3, F), vel, euler, gyro-bias estimate error. Each is a
    Gauss-Markov process passed through a 0.5 s low-pass: an estimator's error is smooth (a plain
    first-order process has a white derivative, which the controllers' D terms would amplify)."""

    def __init__(self, f: int, noise_scale: np.ndarray, trace_hz: float, init: np.ndarray):
        dt = 1.0 / trace_hz
        sig = np.array(
            [EKF_ERRORS[k][0] for k in ("pos_ne", "pos_ne", "pos_d")]
            + [EKF_ERRORS["vel"][0]] * 3
            + [EKF_ERRORS["tilt"][0]] * 2
            + [EKF_ERRORS["yaw"][0]]
            + [EKF_ERRORS["gbias"][0]] * 3
        )
        tau = np.array(
            [EKF_ERRORS[k][1] for k in ("pos_ne", "pos_ne", "pos_d")]
            + [EKF_ERRORS["vel"][1]] * 3
            + [EKF_ERRORS["tilt"][1]] * 2
            + [EKF_ERRORS["yaw"][1]]
            + [EKF_ERRORS["gbias"][1]] * 3
        )
        f32 = np.float32  # errors of centimetres: single precision is ample, and twice as fast
        self.sigma = (sig[None, :, None] * noise_scale[None, None, :]).astype(f32)  # (1, 12, F)
        self.a = np.exp(-dt / tau)[None, :, None].astype(f32)
        self.sb = (self.sigma * np.sqrt(1 - self.a**2)).astype(f32)
        self.state = (self.sigma * init).astype(f32)  # (C, 12, F), stationary start
        self.err = self.state.copy()  # the smoothed error the outputs carry
        self.k_smooth = f32(dt / (dt + EKF_SMOOTH_S))
        self.a_fast = f32(math.exp(-dt / EKF_FAST_TAU_S))
        self.fast_sigma: np.ndarray | None = None  # (F,) sigma of the fast velocity error
        self.fast = np.zeros((init.shape[0], 3, f), f32)  # (C, 3, F)

    def step(self, noise: np.ndarray, fast_noise: np.ndarray | None = None) -> None:
        """noise (C, 12, F); fast_noise (C, 3, F) for the fast velocity error."""
        self.state *= self.a
        self.state += self.sb * noise
        self.err += self.k_smooth * (self.state - self.err)
        if fast_noise is not None and self.fast_sigma is not None:
            self.fast *= self.a_fast
            self.fast += (self.fast_sigma * math.sqrt(1 - self.a_fast**2)) * fast_noise


def esc_rpm(rpm: np.ndarray, noise: np.ndarray, spinning: np.ndarray) -> np.ndarray:
    q = 100.0 / POLE_PAIRS
    meas = rpm * (1.0 + ESC_RPM_NOISE * noise)
    return np.where(spinning, np.round(meas / q) * q, 0.0)


_TABLE: list[np.ndarray] = []
NOISE_TABLE_SIZE = 1 << 23
NOISE_WINDOW_MAX = 1 << 16  # offsets do not depend on the physics rate


def noise_table() -> np.ndarray:
    """2^23 standard normals (float32, fixed seed), built once per process. Each flight's noise for
    a simulated second is the normalised sum of two windows of it at offsets drawn from the flight's
    own generator: two integers per flight and second instead of thousands of normal draws (which
    cost a third of the step time). Two flights' noise is half-correlated for a second when one of
    their windows overlap (about 0.5 % of flight-pair-seconds), fully only when both do (~1e-5)."""
    if not _TABLE:
        _TABLE.append(
            np.random.default_rng(0x5EED).standard_normal(NOISE_TABLE_SIZE, dtype=np.float32)
        )
    return _TABLE[0]
