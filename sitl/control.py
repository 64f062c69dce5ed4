"""ArduCopter's control structure with its default gains, batched over flights.

- Position (AC_PosControl, run at 100 Hz here): horizontal position P -> velocity target (+ the
  mission's feed-forward), velocity PID -> acceleration, acceleration -> lean angles
  (``accel_to_lean_angles``), limited by ANGLE_MAX. Vertical: position P -> climb rate, velocity P
  -> vertical acceleration, acceleration PID around the hover throttle (gains in ArduPilot's cm
  units, output / 1000), angle boost, hover-throttle learning (MOT_HOVER_LEARN = 2).
- Attitude (AC_AttitudeControl_Multi, 400 Hz): input shaping with ATC_INPUT_TC, yaw slew limit,
  quaternion attitude error, angle P -> body-rate targets plus feed-forward.
- Rates (AC_PID, 400 Hz): target filter FLTT, error filter FLTE, derivative filter FLTD, I with IMAX.
- Mixer (AP_MotorsMatrix::output_armed_stabilizing): voltage compensation, yaw headroom, roll/pitch
  priority with rpy scaling, throttle adjustment, then thrust linearisation
  (AP_Motors_Thrust_Linearization: MOT_THST_EXPO, battery voltage scaling, MOT_SPIN_MIN/MAX).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sitl.airframe import GRAVITY_MPS2

# the speed the ESC gives MOT_SPIN_MIN, over the speed at full drive (ground idle at MOT_SPIN_ARM
# scales from it with the output), and its rise with the drive above it until the thrust curve's
# speed takes over (at a drive of 0.19 with MOT_THST_EXPO 0.65)
SPIN_MIN_SPEED = 0.25
IDLE_SPEED_SLOPE = 0.25


@dataclass(frozen=True)
class Gains:
    """ArduCopter 4.x defaults (parameter names in the comments)."""

    pos_xy_p: float = 1.0  # PSC_POSXY_P
    vel_xy_p: float = 2.0  # PSC_VELXY_P
    vel_xy_i: float = 1.0  # PSC_VELXY_I
    vel_xy_d: float = 0.5  # PSC_VELXY_D
    vel_xy_imax: float = 10.0  # PSC_VELXY_IMAX 1000 cm/s^2
    vel_xy_filt_hz: float = 5.0  # PSC_VELXY_FLTE / FLTD
    acc_xy_filt_hz: float = 0.0  # PSC_ACC_XY_FILT (Copter 4.0; 0 = off, as in 4.1+)
    pos_z_p: float = 1.0  # PSC_POSZ_P
    vel_z_p: float = 5.0  # PSC_VELZ_P
    acc_z_p: float = 0.5  # PSC_ACCZ_P (per cm/s^2, output / 1000)
    acc_z_i: float = 1.0  # PSC_ACCZ_I
    acc_z_imax: float = 800.0  # PSC_ACCZ_IMAX
    acc_z_filt_hz: float = 20.0  # PSC_ACCZ_FLTE
    angle_max_rad: float = math.radians(30.0)  # ANGLE_MAX 3000
    ang_p: tuple[float, float, float] = (4.5, 4.5, 4.5)  # ATC_ANG_RLL_P, _PIT_P, _YAW_P
    input_tc_s: float = 0.15  # ATC_INPUT_TC
    slew_yaw_radps: float = math.radians(60.0)  # ATC_SLEW_YAW 6000
    rate_p: tuple[float, float, float] = (0.135, 0.135, 0.18)  # ATC_RAT_RLL_P, _PIT_P, _YAW_P
    rate_i: tuple[float, float, float] = (0.135, 0.135, 0.018)
    rate_d: tuple[float, float, float] = (0.0036, 0.0036, 0.0)
    rate_imax: float = 0.5
    rate_fltt_hz: tuple[float, float, float] = (20.0, 20.0, 20.0)
    rate_flte_hz: tuple[float, float, float] = (0.0, 0.0, 2.5)
    rate_fltd_hz: tuple[float, float, float] = (20.0, 20.0, 0.0)
    gyro_filter_hz: float = 20.0  # INS_GYRO_FILTER
    # the harmonic notch on the gyro, tracking the blade-pass frequency of the ESC-reported rotor
    # speed (INS_HNTCH_MODE 3); off as on the real logs of ../shared (INS_HNTCH_ENABLE 0)
    hntch_enable: bool = False  # INS_HNTCH_ENABLE
    hntch_freq_hz: float = 80.0  # INS_HNTCH_FREQ: the lowest centre
    hntch_bw_hz: float = 40.0  # INS_HNTCH_BW
    hntch_att_db: float = 40.0  # INS_HNTCH_ATT
    thr_mix: float = 0.5  # ATC_THR_MIX_MAX
    hover_learn_tc_s: float = 2.0
    # motors
    thst_expo: float = 0.65  # MOT_THST_EXPO
    spin_arm: float = 0.10  # MOT_SPIN_ARM
    spin_min: float = 0.15  # MOT_SPIN_MIN
    spin_max: float = 0.95  # MOT_SPIN_MAX
    yaw_headroom: float = 200.0  # MOT_YAW_HEADROOM
    pwm_min: float = 1000.0  # MOT_PWM_MIN
    pwm_max: float = 2000.0  # MOT_PWM_MAX
    batt_volt_filt_hz: float = 0.5

    def params(self) -> dict[str, float]:
        """The PARM values a log of this vehicle carries."""
        return {
            "PSC_POSXY_P": self.pos_xy_p,
            "PSC_VELXY_P": self.vel_xy_p,
            "PSC_VELXY_I": self.vel_xy_i,
            "PSC_VELXY_D": self.vel_xy_d,
            "PSC_ACC_XY_FILT": self.acc_xy_filt_hz,
            "PSC_POSZ_P": self.pos_z_p,
            "PSC_VELZ_P": self.vel_z_p,
            "PSC_ACCZ_P": self.acc_z_p,
            "PSC_ACCZ_I": self.acc_z_i,
            "PSC_ACCZ_IMAX": self.acc_z_imax,
            "ANGLE_MAX": round(math.degrees(self.angle_max_rad) * 100),
            "ATC_ANG_RLL_P": self.ang_p[0],
            "ATC_ANG_PIT_P": self.ang_p[1],
            "ATC_ANG_YAW_P": self.ang_p[2],
            "ATC_INPUT_TC": self.input_tc_s,
            "ATC_RAT_RLL_P": self.rate_p[0],
            "ATC_RAT_RLL_I": self.rate_i[0],
            "ATC_RAT_RLL_D": self.rate_d[0],
            "ATC_RAT_PIT_P": self.rate_p[1],
            "ATC_RAT_PIT_I": self.rate_i[1],
            "ATC_RAT_PIT_D": self.rate_d[1],
            "ATC_RAT_YAW_P": self.rate_p[2],
            "ATC_RAT_YAW_I": self.rate_i[2],
            "ATC_RAT_YAW_D": self.rate_d[2],
            "INS_GYRO_FILTER": self.gyro_filter_hz,
            "MOT_THST_EXPO": self.thst_expo,
            "MOT_SPIN_ARM": self.spin_arm,
            "MOT_SPIN_MIN": self.spin_min,
            "MOT_SPIN_MAX": self.spin_max,
            "MOT_YAW_HEADROOM": self.yaw_headroom,
            "MOT_PWM_MIN": self.pwm_min,
            "MOT_PWM_MAX": self.pwm_max,
            "MOT_HOVER_LEARN": 2.0,
        } | (self._notch_params() if self.hntch_enable else {})

    def _notch_params(self) -> dict[str, float]:
        return {
            "INS_HNTCH_ENABLE": 1.0,
            "INS_HNTCH_MODE": 3.0,  # ESC telemetry
            "INS_HNTCH_FREQ": self.hntch_freq_hz,
            "INS_HNTCH_BW": self.hntch_bw_hz,
            "INS_HNTCH_ATT": self.hntch_att_db,
        }


class HarmonicNotch:
    """ArduPilot's gyro notch (``NotchFilter``, a biquad) on (3, F) gyro samples, its centre set
    per flight by ``set_center`` (the slow tick, from the rotor speed); quality from the bandwidth
    (Q = centre / bandwidth), depth ``att_db`` at the centre."""

    def __init__(self, flights: int, g: Gains) -> None:
        self.g = g
        self.x1 = np.zeros((3, flights))
        self.x2 = np.zeros((3, flights))
        self.y1 = np.zeros((3, flights))
        self.y2 = np.zeros((3, flights))
        self.b = np.tile(np.array([[1.0], [0.0], [0.0]]), (1, flights))  # (3 taps, F): pass-through
        self.a = np.zeros((2, flights))
        self.center_hz = np.zeros(flights)

    def set_center(self, hz: np.ndarray, dt: float) -> None:
        """The notch at ``hz`` (F,) (no lower than INS_HNTCH_FREQ, below the Nyquist rate)."""
        g = self.g
        f = np.clip(hz, g.hntch_freq_hz, 0.45 / dt)
        self.center_hz = f
        w = 2 * math.pi * f * dt
        alpha = np.sin(w) * g.hntch_bw_hz / (2 * f)
        depth = 10 ** (-g.hntch_att_db / 40.0)
        a0 = 1 + alpha
        cw = -2 * np.cos(w)
        self.b = np.stack([1 + alpha * depth**2, cw, 1 - alpha * depth**2]) / a0
        self.a = np.stack([cw, 1 - alpha]) / a0

    def apply(self, x: np.ndarray) -> np.ndarray:
        b0, b1, b2 = self.b
        a1, a2 = self.a
        y = b0 * x + b1 * self.x1 + b2 * self.x2 - a1 * self.y1 - a2 * self.y2
        self.x2, self.x1 = self.x1, x.copy()
        self.y2, self.y1 = self.y1, y
        return y


def _lpf_alpha(hz: float, dt: float) -> float:
    """First-order low-pass coefficient as in ArduPilot's LowPassFilter (0 Hz: no filtering)."""
    if hz <= 0:
        return 1.0
    rc = 1.0 / (2 * math.pi * hz)
    return dt / (dt + rc)


def _wrap_pi(a: np.ndarray) -> np.ndarray:
    """Angle into [-pi, pi] (rint is five times faster than np.remainder)."""
    return a - (2 * math.pi) * np.rint(a * (0.5 / math.pi))


def _clamp(a: np.ndarray, lim: float | np.ndarray) -> np.ndarray:
    """Symmetric clip (np.clip is several times slower on small arrays)."""
    return np.minimum(np.maximum(a, -lim), lim)


def lift_max(v_norm: np.ndarray, expo: float) -> np.ndarray:
    return v_norm * (1 - expo) + expo * v_norm * v_norm


def thrust_to_ratio(thrust: np.ndarray, lmax: np.ndarray, expo: float) -> np.ndarray:
    """apply_thrust_curve_and_volt_scaling before the battery scale: thrust (0..1) -> throttle ratio."""
    return ((expo - 1.0) + np.sqrt((1.0 - expo) ** 2 + 4.0 * expo * lmax * thrust)) / (2.0 * expo)


class Mixer:
    """AP_MotorsMatrix for one frame, batched: (R, F) outputs."""

    def __init__(self, roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray, g: Gains):
        self.rf, self.pf, self.yf = roll[:, None], pitch[:, None], yaw[:, None]  # (R, 1)
        self.g = g

    def mix(
        self,
        roll_in: np.ndarray,
        pitch_in: np.ndarray,
        yaw_in: np.ndarray,
        throttle_in: np.ndarray,
        throttle_avg_max: np.ndarray,
        v_norm_filt: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Returns (thrust (R, F) as the mixer computes it, throttle ratio (R, F) in 0..1)."""
        g = self.g
        lmax = lift_max(v_norm_filt, g.thst_expo)
        comp = 1.0 / lmax
        roll_t, pitch_t, yaw_t = roll_in * comp, pitch_in * comp, yaw_in * comp
        thr = np.minimum(np.maximum(throttle_in * comp, 0.0), 1.0)
        avg_max = np.minimum(np.maximum(throttle_avg_max * comp, thr), 1.0)
        best_rpy = np.minimum(0.5, avg_max)
        rp = roll_t * self.rf + pitch_t * self.pf  # (R, F)
        # yaw headroom
        room = np.where(yaw_t * self.yf > 0, 1.0 - (best_rpy + rp), best_rpy + rp)
        yaw_allowed = (np.maximum(room, 0.0) / np.abs(self.yf)).min(axis=0)
        yaw_allowed = np.maximum(yaw_allowed, g.yaw_headroom * 0.001)
        yaw_t = _clamp(yaw_t, yaw_allowed)
        rpy = rp + yaw_t * self.yf
        lo, hi = rpy.min(axis=0), rpy.max(axis=0)
        scale = np.where(hi - lo > 1.0, 1.0 / np.maximum(hi - lo, 1e-9), 1.0)
        scale = np.where(
            avg_max + lo < 0, np.minimum(scale, -avg_max / np.minimum(lo, -1e-9)), scale
        )
        lo, hi = lo * scale, hi * scale
        best = -lo
        adj = thr - best
        adj = np.where(scale < 1.0, 0.0, np.minimum(np.maximum(adj, 0.0), 1.0 - (best + hi)))
        thrust = (best + adj) + scale * rpy
        # thrust_to_ratio folded: ((e-1) + sqrt((1-e)^2 + 4 e lmax t)) / (2 e) / v_filt
        e = g.thst_expo
        ratio = np.maximum(thrust, 0.0)
        ratio *= lmax * (1.0 / e)
        ratio += ((1.0 - e) / (2.0 * e)) ** 2
        np.sqrt(ratio, out=ratio)
        ratio += (e - 1.0) / (2.0 * e)
        ratio *= 1.0 / v_norm_filt
        return thrust, np.minimum(ratio, 1.0, out=ratio)


class Controller:
    """Position, attitude and rate controllers and the mixer for F flights."""

    def __init__(self, f: int, mixer: Mixer, g: Gains, hover_thr: np.ndarray, yaw0: np.ndarray):
        self.g, self.mixer, self.f = g, mixer, f
        z3 = np.zeros((3, f))
        self.vel_i = z3[:2].copy()
        self.vel_err_f = z3[:2].copy()
        self.vel_derr_f = z3[:2].copy()
        self.acc_xy_f = z3[:2].copy()
        self.acc_z_i = np.zeros(f)
        self.acc_z_meas = np.zeros(f)
        self.hover_thr = hover_thr.copy()
        self.throttle_in = np.zeros(f)
        self.cmd_euler = z3.copy()  # lean angles and yaw from the position controller
        self.shaped = z3.copy()  # shaped attitude target
        self.shaped[2] = yaw0
        self.cmd_euler[2] = yaw0
        self.rate_target = z3.copy()
        self.rate_tgt_f = z3.copy()
        self.rate_err_f = z3.copy()
        self.rate_derr_f = z3.copy()
        self.rate_err_prev = z3.copy()
        self.rate_i = z3.copy()
        self.gyro_f = z3.copy()
        self.notch = HarmonicNotch(f, g) if g.hntch_enable else None
        self.out = np.zeros((4, f))  # roll, pitch, yaw, throttle mixer inputs
        self.v_filt = np.ones(f)
        self.thrust = np.zeros((mixer.rf.shape[0], f))
        self.actuator = np.zeros((mixer.rf.shape[0], f))
        self.ratio = np.zeros((mixer.rf.shape[0], f))
        self._k_dt = -1.0
        # per-flight rate-loop tune: P, I, D scale factors (3, F) on the gains; None: the gains
        self.rate_scale: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        # per flight: voltage compensation on (MOT_BAT_VOLT_MAX set); None: on for every flight
        self.compensate: np.ndarray | None = None

    # ------------------------------------------------------------------ position (100 Hz)
    def position(
        self,
        ref_pos: np.ndarray,
        ref_vel: np.ndarray,
        ref_acc: np.ndarray,
        ref_yaw: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        accel_ned: np.ndarray,
        euler: np.ndarray,
        flying: np.ndarray,
        integrate: np.ndarray,
        dt: float,
    ) -> None:
        self._horizontal(ref_pos, ref_vel, ref_acc, pos, vel, euler, flying, integrate, dt)
        self.cmd_euler[2] = ref_yaw
        self._vertical(ref_pos, ref_vel, ref_acc, pos, vel, accel_ned, euler, flying, integrate, dt)

    def _horizontal(
        self,
        ref_pos: np.ndarray,
        ref_vel: np.ndarray,
        ref_acc: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        euler: np.ndarray,
        flying: np.ndarray,
        integrate: np.ndarray,
        dt: float,
    ) -> None:
        """Position P, velocity PID, acceleration to lean angles (ANGLE_MAX)."""
        g = self.g
        vt = ref_vel[:2] + g.pos_xy_p * (ref_pos[:2] - pos[:2])
        err = vt - vel[:2]
        a = _lpf_alpha(g.vel_xy_filt_hz, dt)
        prev = self.vel_err_f.copy()
        self.vel_err_f += a * (err - self.vel_err_f)
        self.vel_derr_f += a * ((self.vel_err_f - prev) * (1.0 / dt) - self.vel_derr_f)
        self.vel_i = np.where(
            integrate,
            np.clip(self.vel_i + g.vel_xy_i * err * dt, -g.vel_xy_imax, g.vel_xy_imax),
            0.0,
        )
        acc = ref_acc[:2] + g.vel_xy_p * self.vel_err_f + self.vel_i + g.vel_xy_d * self.vel_derr_f
        amax = GRAVITY_MPS2 * math.tan(g.angle_max_rad)
        norm = np.sqrt(acc[0] ** 2 + acc[1] ** 2)
        acc = acc * np.minimum(1.0, amax / np.maximum(norm, 1e-9))
        # PSC_ACC_XY_FILT: the acceleration target is low-passed before it becomes lean angles
        self.acc_xy_f += _lpf_alpha(g.acc_xy_filt_hz, dt) * (acc - self.acc_xy_f)
        acc = np.where(flying, self.acc_xy_f, 0.0)
        self.acc_xy_f = acc.copy()
        e32 = euler.astype(np.float32)  # float32 trigonometry: fast, ample for lean angles
        cy, sy = np.cos(e32[2]), np.sin(e32[2])
        fwd = acc[0] * cy + acc[1] * sy
        right = -acc[0] * sy + acc[1] * cy
        pitch = -np.arctan((fwd / GRAVITY_MPS2).astype(np.float32))
        roll = np.arctan((right * np.cos(pitch) / GRAVITY_MPS2).astype(np.float32))
        self.cmd_euler[0] = np.where(flying, roll, 0.0)
        self.cmd_euler[1] = np.where(flying, pitch, 0.0)

    def _vertical(
        self,
        ref_pos: np.ndarray,
        ref_vel: np.ndarray,
        ref_acc: np.ndarray,
        pos: np.ndarray,
        vel: np.ndarray,
        accel_ned: np.ndarray,
        euler: np.ndarray,
        flying: np.ndarray,
        integrate: np.ndarray,
        dt: float,
    ) -> None:
        """Altitude P, climb-rate P, acceleration PID around the hover throttle, angle boost and
        hover-throttle learning."""
        g = self.g
        e32 = euler.astype(np.float32)
        # vertical (NED down); ArduPilot's accel loop works in cm/s^2 upwards
        vz_t = np.clip(ref_vel[2] + g.pos_z_p * (ref_pos[2] - pos[2]), -3.0, 2.0)
        az_t = ref_acc[2] + g.vel_z_p * (vz_t - vel[2])
        a = _lpf_alpha(g.acc_z_filt_hz, dt)
        self.acc_z_meas += a * (-accel_ned[2] - self.acc_z_meas)
        err_cm = 100.0 * (-az_t - self.acc_z_meas)
        self.acc_z_i = np.where(
            integrate,
            np.clip(self.acc_z_i + g.acc_z_i * err_cm * dt, -g.acc_z_imax, g.acc_z_imax),
            0.0,
        )
        thr = self.hover_thr + 0.001 * (g.acc_z_p * err_cm + self.acc_z_i)
        c2 = np.cos(e32[:2])
        cos_tilt = c2[0] * c2[1]
        thr = np.clip(thr, 0.0, 1.0) / np.clip(cos_tilt, 0.5, 1.0)
        self.throttle_in = np.where(flying, np.clip(thr, 0.0, 1.0), 0.0)
        # MOT_HOVER_LEARN: follow the throttle while level and not climbing
        steady = integrate & (np.abs(vel[2]) < 0.5) & (cos_tilt > 0.97)
        k = dt / (dt + g.hover_learn_tc_s)
        learned = np.clip(
            self.hover_thr + k * (self.throttle_in * cos_tilt - self.hover_thr), 0.125, 0.6875
        )
        self.hover_thr = np.where(steady, learned, self.hover_thr)

    # ------------------------------------------------------------------ attitude + rate (400 Hz)
    def attitude_rate(
        self, q: np.ndarray, gyro: np.ndarray, flying: np.ndarray, integrate: np.ndarray, dt: float
    ) -> None:
        g = self.g
        if self._k_dt != dt:
            self._set_rate_consts(dt)
        if self.notch is not None:
            gyro = self.notch.apply(gyro)
        self.gyro_f += self._a_gyro * (gyro - self.gyro_f)
        k = dt / g.input_tc_s
        sh = self.shaped
        d_rp = k * (self.cmd_euler[:2] - sh[:2])
        sh[:2] += d_rp
        dyaw = _clamp(_wrap_pi(self.cmd_euler[2] - sh[2]) * (1.0 / g.input_tc_s), g.slew_yaw_radps)
        sh[2] = _wrap_pi(sh[2] + dyaw * dt)
        # target quaternion from the shaped Euler angles (float32 trigonometry: fast, ample)
        half = (0.5 * sh).astype(np.float32)
        c, s_ = np.cos(half), np.sin(half)
        cr, cp, cy = c
        sr, sp, sy = s_
        tw = cr * cp * cy + sr * sp * sy
        tx = sr * cp * cy - cr * sp * sy
        ty = cr * sp * cy + sr * cp * sy
        tz = cr * cp * sy - sr * sp * cy
        # error rotation q_err = conj(q) * q_target, as a rotation vector (small-angle form)
        w, x, y, z = q
        ew = w * tw + x * tx + y * ty + z * tz
        sgn = np.where(ew < 0, -2.0, 2.0)
        rt = self.rate_target
        rt[0] = (w * tx - x * tw - y * tz + z * ty) * sgn
        rt[1] = (w * ty + x * tz - y * tw - z * tx) * sgn
        rt[2] = (w * tz - x * ty + y * tx - z * tw) * sgn
        rt *= self._p_ang
        rt[:2] += d_rp * (1.0 / dt)
        rt[2] += dyaw
        # rate PIDs (AC_PID: target, error and derivative filters)
        self.rate_tgt_f += self._at * (rt - self.rate_tgt_f)
        err = self.rate_tgt_f - self.gyro_f
        d_err = self._ae * (err - self.rate_err_f)
        self.rate_err_f += d_err
        self.rate_derr_f += self._ad * (d_err * (1.0 / dt) - self.rate_derr_f)
        self.rate_i += self._ki_dt * self.rate_err_f
        np.minimum(self.rate_i, g.rate_imax, out=self.rate_i)
        np.maximum(self.rate_i, -g.rate_imax, out=self.rate_i)
        self.rate_i *= integrate
        out = self._kp * self.rate_err_f + self.rate_i + self._kd * self.rate_derr_f
        out = _clamp(out, 1.0)
        out *= flying
        self.out[:3] = out
        self.out[3] = self.throttle_in

    def _set_rate_consts(self, dt: float) -> None:
        g = self.g
        self._k_dt = dt
        self._a_gyro = _lpf_alpha(g.gyro_filter_hz, dt)
        self._at = np.array([_lpf_alpha(h, dt) for h in g.rate_fltt_hz])[:, None]
        self._ae = np.array([_lpf_alpha(h, dt) for h in g.rate_flte_hz])[:, None]
        self._ad = np.array([_lpf_alpha(h, dt) for h in g.rate_fltd_hz])[:, None]
        self._ki_dt = np.array(g.rate_i)[:, None] * dt
        self._kp = np.array(g.rate_p)[:, None]
        self._kd = np.array(g.rate_d)[:, None]
        if self.rate_scale is not None:
            p, i, d = self.rate_scale
            self._kp, self._ki_dt, self._kd = self._kp * p, self._ki_dt * i, self._kd * d
        self._p_ang = np.array(g.ang_p)[:, None]

    def motors(
        self, v_batt_norm: np.ndarray, armed: np.ndarray, flying: np.ndarray, dt: float
    ) -> np.ndarray:
        """Mixer and output stage; returns the throttle ratio (R, F) in 0..1 above MOT_SPIN_MIN and
        sets ``actuator`` (0 disarmed, MOT_SPIN_ARM when armed on the ground)."""
        g = self.g
        self.v_filt += _lpf_alpha(g.batt_volt_filt_hz, dt) * (v_batt_norm - self.v_filt)
        thr = self.out[3]
        avg_max = np.maximum(thr, thr * (1 - g.thr_mix) + self.hover_thr * g.thr_mix)
        vf = np.minimum(np.maximum(self.v_filt, 0.5), 1.0)
        if self.compensate is not None:  # MOT_BAT_VOLT_MAX 0: no compensation
            vf = np.where(self.compensate, vf, 1.0)
        thrust, ratio = self.mixer.mix(self.out[0], self.out[1], self.out[2], thr, avg_max, vf)
        self.thrust, self.ratio = thrust, ratio
        return ratio

    def actuator_now(self, armed: np.ndarray, flying: np.ndarray) -> np.ndarray:
        """The motor outputs (R, F) in 0..1 as RCOU shows them."""
        g = self.g
        act = g.spin_min + (g.spin_max - g.spin_min) * self.ratio
        self.actuator = np.where(flying, act, np.where(armed, g.spin_arm, 0.0))
        return self.actuator


def ratio_to_speed(
    ratio: np.ndarray,
    v_norm: np.ndarray,
    speed_max: np.ndarray,
    armed: np.ndarray,
    flying: np.ndarray,
    g: Gains,
    idle: bool = False,
) -> np.ndarray:
    """The ESC and motor at steady state: throttle ratio (R, F) to rotor speed (rad/s).

    Above MOT_SPIN_MIN thrust follows ArduPilot's curve (1-e) r + e r^2 of the drive r = ratio times
    the battery voltage over MOT_BAT_VOLT_MAX; ``speed_max`` (R, F) is the speed at r = 1. Armed on
    the ground the motors idle at MOT_SPIN_ARM, a speed proportional to that output. With ``idle``
    (the realism effect) a flying motor turned down to MOT_SPIN_MIN keeps the speed the ESC gives
    that output (``SPIN_MIN_SPEED`` of full speed, rising by ``IDLE_SPEED_SLOPE`` per unit drive
    until the curve's speed is higher), where the curve alone puts zero thrust and zero speed: a
    real motor at MOT_SPIN_MIN spins with a little thrust, faster as its output rises.
    """
    r = ratio * v_norm
    om = np.sqrt(r * ((1 - g.thst_expo) + g.thst_expo * r)) * speed_max
    if idle:
        om = np.maximum(om, (SPIN_MIN_SPEED * v_norm + IDLE_SPEED_SLOPE * r) * speed_max)
    ground = np.where(armed, SPIN_MIN_SPEED * g.spin_arm / g.spin_min, 0.0) * v_norm
    return np.where(flying, om, ground * speed_max)


def hover_trim(
    v: dict[str, np.ndarray], mixer: Mixer, g: Gains, v_norm: float
) -> dict[str, np.ndarray]:
    """The analytic hover solution of one vehicle (``Vehicle.flight(i)``): the mixer inputs
    (throttle, roll, pitch, yaw) that balance weight and the three moments with the rotor factors in
    effect, and per-rotor thrust (N), speed (rpm) and motor output (PWM us) at the battery voltage
    ``v_norm`` (over MOT_BAT_VOLT_MAX). The mixer is linear there, so this is exact in steady hover."""
    rf, pf, yf = mixer.rf[:, 0], mixer.pf[:, 0], mixer.yf[:, 0]
    s2 = v["speed_f"] ** 2
    om2 = float(v["omega_max"]) ** 2
    gt = v["kt"] * v["thrust_f"] * s2 * om2  # thrust per unit mixer thrust
    gq = v["kq"] * v["torque_f"] * s2 * om2
    basis = np.stack([np.ones_like(rf), rf, pf, yf], axis=1)  # (R, 4)
    a = np.stack(
        [gt @ basis, (-v["ry"] * gt) @ basis, (v["rx"] * gt) @ basis, (v["spin"] * gq) @ basis]
    )
    x = np.linalg.solve(a, np.array([float(v["mass"]) * GRAVITY_MPS2, 0.0, 0.0, 0.0]))
    t = basis @ x  # mixer thrust per rotor, at MOT_BAT_VOLT_MAX
    thrust = gt * t
    omega = np.sqrt(thrust / (v["kt"] * v["thrust_f"]))
    # invert the plant: thrust fraction t = (1-e) r + e r^2 of the drive r = ratio * V/V_max
    ratio = thrust_to_ratio(np.clip(t, 0.0, 1.0), np.array(1.0), g.thst_expo) / v_norm
    act = g.spin_min + (g.spin_max - g.spin_min) * ratio
    return {
        "mixer_in": x,
        "thrust_n": thrust,
        "rpm": omega * 60.0 / (2 * math.pi),
        "pwm_us": g.pwm_min + (g.pwm_max - g.pwm_min) * act,
    }
