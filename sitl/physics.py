"""Batched 6-DOF multirotor physics: rigid body, rotors, motors, battery. Arrays are (3, F) for
vectors, (R, F) for rotors, (F,) for scalars (F flights), so components are cheap views.

World NED, body FRD, quaternion body-to-NED (w, x, y, z). Per physics step:
- motor + ESC: first-order lag of rotor speed towards the commanded steady speed (exact discrete);
- rotor i: thrust kT_i rho/rho0 eta_i Omega_i^2 (1 + c_tl v_inplane^2) (translational lift),
  torque kQ_i rho/rho0 zeta_i Omega_i^2 plus the reaction J_r dOmega/dt, rotor drag
  -k_d Omega_i v_inplane (H-force), and a rotating in-plane imbalance force at the rotor phase;
- body drag 0.5 rho CdA |v| v per body axis, on the airspeed (wind subtracted);
- Newton-Euler with diagonal inertia, semi-implicit Euler, quaternion renormalised;
- ground plane at D = 0: a vehicle whose thrust cannot lift it rests there.
Battery: open-circuit voltage from a LiPo curve of the state of charge, minus I R sag; current
from the shaft power sum kQ Omega^3 over the motor efficiency, plus avionics.
"""

from __future__ import annotations

import numpy as np

from sitl.airframe import GRAVITY_MPS2, RHO_SEA_LEVEL, AirframeParams

# LiPo open-circuit voltage per cell against state of charge (typical discharge curve at low C)
_SOC = np.array([0.0, 0.05, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0])
_OCV = np.array([3.30, 3.50, 3.60, 3.68, 3.73, 3.77, 3.80, 3.84, 3.89, 3.96, 4.06, 4.20])
CELL_V_MAX = 4.2


def cell_ocv(soc: np.ndarray) -> np.ndarray:
    return np.interp(soc, _SOC, _OCV)


class Vehicle:
    """The realised physical parameters of F flights (airframe plus per-flight variation)."""

    def __init__(
        self,
        airframes: list[AirframeParams],
        payload_scale: np.ndarray,  # (F,)
        cg_shift_m: np.ndarray,  # (3, F)
        rho: np.ndarray,  # (F,)
        battery_r_scale: np.ndarray,  # (F,)
    ):
        r = airframes[0].rotor_count
        f = len(airframes)
        self.rotor_count, self.flights = r, f
        self.mass = np.array([a.mass_kg for a in airframes]) * payload_scale
        self.inertia = np.array([a.inertia_kgm2 for a in airframes]).T * payload_scale  # (3, F)
        xyz = np.stack([a.motor_xyz_m() for a in airframes], axis=-1)  # (R, 3, F)
        xyz = xyz - cg_shift_m[None, :, :]
        self.rx, self.ry, self.rz = xyz[:, 0, :].copy(), xyz[:, 1, :].copy(), xyz[:, 2, :].copy()
        from monitor.pipeline.frames import frame_by_name

        frame = frame_by_name(airframes[0].frame)
        self.spin = np.array([m.rotation for m in frame.motors], float)[:, None]  # (R, 1) CCW +1
        self.rho = rho
        dens = (rho / RHO_SEA_LEVEL)[None, :]
        self.kt = np.array([a.kt for a in airframes]).T * dens  # (R, F)
        self.kq = np.array([a.kq for a in airframes]).T * dens
        self.tau = np.array([a.motor_tau_s for a in airframes]).T
        self.imb_base = np.array([a.imbalance_kgm for a in airframes]).T
        self.jr = np.array([a.rotor_inertia_kgm2 for a in airframes])[None, :]
        self.omega_max = np.array([a.omega_max_radps for a in airframes])  # (F,)
        self.kd = np.array([a.rotor_drag_ns for a in airframes])
        self.tl = np.array([a.translational_lift_per_mps2 for a in airframes])
        self.cda = np.array([a.body_cda_m2 for a in airframes]).T  # (3, F)
        self.cells = np.array([a.battery_cells for a in airframes], float)
        self.v_max = self.cells * CELL_V_MAX
        self.inv_v_max = 1.0 / self.v_max
        self.capacity_ah = np.array([a.battery_capacity_mah for a in airframes]) / 1000.0
        self.batt_r = np.array([a.battery_r_ohm for a in airframes]) * battery_r_scale
        self.avionics_a = np.array([a.avionics_a for a in airframes])
        self.eff = np.array([a.motor_efficiency for a in airframes])
        self.radius = np.array([a.prop_d_m / 2 for a in airframes])
        self._init_factors(r, f)

    def _init_factors(self, r: int, f: int) -> None:
        """Fault and asymmetry factors at their healthy values, and the constants of the step."""
        # fault factors in effect (R, F); the simulator updates them at onsets
        self.thrust_f = np.ones((r, f))
        self.torque_f = np.ones((r, f))
        self.speed_f = np.ones((r, f))
        self.imb_kgm = self.imb_base.copy()
        self.aero_imb = np.zeros((r, f))
        # healthy asymmetry (sitl.effects): ESC gain, yaw moment per newton of a tilted motor
        self.esc_gain = np.ones((r, f))
        self.tilt_yaw_m = np.zeros((r, f))
        self.has_tilt = False
        # external moments (body axes, N m), set by the simulator's slow tick (sitl.effects)
        self.ext_moment: np.ndarray | None = None
        # battery polarisation (RC element beside the internal resistance)
        self.polar_r = np.zeros(f)
        self.polar_tau_s = np.full(f, 60.0)
        # derived, for the step
        self.inv_m = 1.0 / self.mass
        self.inv_i = 1.0 / self.inertia
        ix, iy, iz = self.inertia
        self.idiff = np.stack([iz - iy, ix - iz, iy - ix])  # (3, F) for w x (I w)
        self.arms = np.stack([-self.ry, self.rx, -np.ones((r, f))])  # (3, R, F): Mx, My, -sum T
        self.neg_half_rho_cda = -0.5 * self.rho[None, :] * self.cda  # (3, F)
        self.spin_f = np.broadcast_to(self.spin, (r, f)).copy()
        self._spin_dt: tuple[float, np.ndarray] = (-1.0, self.spin)
        self.update_faults()

    def flight(self, i: int) -> dict[str, np.ndarray]:
        """Flight i's realised parameters (per-rotor arrays and scalars), for analysis."""
        return {
            "mass": self.mass[i],
            "kt": self.kt[:, i],
            "kq": self.kq[:, i],
            "rx": self.rx[:, i],
            "ry": self.ry[:, i],
            "spin": self.spin[:, 0],
            "thrust_f": self.thrust_f[:, i],
            "torque_f": self.torque_f[:, i],
            "speed_f": self.speed_f[:, i],
            "omega_max": self.omega_max[i],
            "v_max": self.v_max[i],
        }

    def spin_dt(self, dt: float) -> np.ndarray:
        if self._spin_dt[0] != dt:
            self._spin_dt = (dt, self.spin * dt)
        return self._spin_dt[1]

    def update_faults(self) -> None:
        """Recompute the effective constants after a fault factor changed."""
        self.kt_eff = self.kt * self.thrust_f
        self.neg_inv_kt_sum = -1.0 / self.kt_eff.sum(axis=0)
        self.has_aero_imb = bool(np.any(self.aero_imb))
        self.kq_eff = self.kq * self.torque_f
        self.speed_max = self.omega_max[None, :] * self.speed_f * self.esc_gain
        self.has_tilt = bool(np.any(self.tilt_yaw_m))


class State:
    """Rigid body, rotor and battery state of F flights."""

    def __init__(self, v: Vehicle, yaw0: np.ndarray, soc0: np.ndarray, phase0: np.ndarray):
        f, r = v.flights, v.rotor_count
        self.pos = np.zeros((3, f))
        self.vel = np.zeros((3, f))
        self.q = np.zeros((4, f))
        self.q[0] = np.cos(yaw0 / 2)
        self.q[3] = np.sin(yaw0 / 2)
        self.w = np.zeros((3, f))
        self.omega = np.zeros((r, f))
        self.omega_dot = np.zeros((r, f))
        self.phase = phase0.copy()
        self.grounded = np.ones(f, bool)
        self.soc = soc0.copy()
        self.used_mah = np.zeros(f)
        self.current_a = v.avionics_a.copy()
        self.voltage_v = v.cells * cell_ocv(soc0)
        self.accel_ned = np.zeros((3, f))  # true acceleration (gravity excluded)
        self.specific_force_b = np.zeros((3, f))  # what an ideal accelerometer reads
        self.thrust_n = np.zeros((r, f))
        self.om2_mean = np.zeros(f)
        self.om2 = np.zeros((r, f))  # rotor speeds squared, of the last step
        self.cos_phase = np.ones((r, f), np.float32)  # cosines of the rotor phases, last step
        self.v_polar = np.zeros(f)  # voltage across the pack's polarisation element
        self._rot = np.zeros((3, 3, f))

    def rotation_matrix(self) -> np.ndarray:
        """Body-to-NED rotation matrix (3, 3, F) of the quaternion."""
        w, x, y, z = self.q
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
        r = self._rot
        r[0, 0], r[0, 1], r[0, 2] = 1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy)
        r[1, 0], r[1, 1], r[1, 2] = 2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx)
        r[2, 0], r[2, 1], r[2, 2] = 2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)
        return r


_I1, _I2 = [1, 2, 0], [2, 0, 1]  # cyclic index permutations for cross products


def physics_step(
    s: State, v: Vehicle, omega_ss: np.ndarray, wind_ned: np.ndarray, dt: float, alpha: np.ndarray
) -> None:
    """Advance all flights by dt. ``omega_ss`` (R, F): steady rotor speed the ESCs drive towards;
    ``alpha`` (R, F) = 1 - exp(-dt/tau)."""
    rot = s.rotation_matrix()  # (3, 3, F) body to NED
    vb = np.einsum("jif,jf->if", rot, s.vel - wind_ned)  # airspeed in body axes (3, F)
    thrust, torque = _rotors(s, v, omega_ss, vb, dt, alpha)
    fb, m = _body_loads(s, v, vb, thrust, torque, dt)
    _rigid_body(s, v, rot, fb, m, dt)
    _integrate_attitude(s, dt)


def _rotors(
    s: State,
    v: Vehicle,
    omega_ss: np.ndarray,
    vb: np.ndarray,
    dt: float,
    alpha: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Motor lag, rotor thrust (translational lift) and torque (with the spin-up reaction)."""
    ub, vb_ = vb[0], vb[1]
    dom = omega_ss - s.omega
    dom *= alpha
    s.omega += dom
    om = s.omega
    om2 = om * om
    thrust = v.kt_eff * om2
    thrust *= 1.0 + v.tl * (ub * ub + vb_ * vb_)
    s.thrust_n = thrust
    s.omega_dot = dom  # per step here; divided by dt where it is read (``omega_dot_radps2``)
    torque = v.kq_eff * om2
    torque += (v.jr * (1.0 / dt)) * dom
    s.om2 = om2
    return thrust, torque


def _body_loads(
    s: State, v: Vehicle, vb: np.ndarray, thrust: np.ndarray, torque: np.ndarray, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Specific force in body axes (3, F) and moments (3, F): rotor thrust, imbalance, rotor and
    body drag, reaction torques and tilted motors."""
    ub, vb_ = vb[0], vb[1]
    om = s.omega
    # imbalance: rotating in-plane force at the rotor phase (CCW from above = -angle in FRD);
    # float32 trigonometry (10x faster in numpy) is ample for a vibration phase
    s.phase -= v.spin_dt(dt) * om
    fimb = v.imb_kgm * s.om2
    if v.has_aero_imb:
        fimb += v.aero_imb * thrust
    ph = s.phase.astype(np.float32)
    cos_ph = np.cos(ph)
    s.cos_phase = cos_ph
    drag_rotor = v.kd * np.add.reduce(om, axis=0)
    m = np.einsum("crf,rf->cf", v.arms, thrust)  # roll and pitch moments, -sum T
    fb = vb * np.abs(vb)
    fb *= v.neg_half_rho_cda
    fb[0] += np.einsum("rf,rf->f", fimb, cos_ph) - drag_rotor * ub
    fb[1] += np.einsum("rf,rf->f", fimb, np.sin(ph)) - drag_rotor * vb_
    fb[2] += m[2]
    s.om2_mean = m[2] * v.neg_inv_kt_sum  # mean Omega^2 (near enough) from the thrust sum
    fb *= v.inv_m
    m[2] = np.einsum("rf,rf->f", v.spin_f, torque)
    if v.has_tilt:
        m[2] += np.einsum("rf,rf->f", v.tilt_yaw_m, thrust)
    if v.ext_moment is not None:
        m += v.ext_moment
    return fb, m


def _rigid_body(
    s: State, v: Vehicle, rot: np.ndarray, fb: np.ndarray, m: np.ndarray, dt: float
) -> None:
    """Euler's equations with diagonal inertia, Newton in NED, and the ground plane at D = 0."""
    w = s.w
    wdot = m - v.idiff * w[_I1] * w[_I2]
    wdot *= v.inv_i
    acc = np.einsum("ijf,jf->if", rot, fb)
    acc[2] += GRAVITY_MPS2
    s.vel += acc * dt
    s.pos += s.vel * dt
    w += wdot * dt
    grounded = s.pos[2] >= 0.0
    s.grounded = grounded
    if grounded.any():
        s.pos[2] = np.where(grounded, 0.0, s.pos[2])
        g = grounded[None, :]
        s.vel = np.where(g, 0.0, s.vel)
        s.w = np.where(g, 0.0, s.w)
        acc = np.where(g, 0.0, acc)
        fb = np.where(g, -GRAVITY_MPS2 * rot[2], fb)
    s.accel_ned = acc
    s.specific_force_b = fb


def _integrate_attitude(s: State, dt: float) -> None:
    """q <- q + q (x) (0, w dt/2), renormalised."""
    wh = s.w * (0.5 * dt)
    q = s.q
    qv = q[1:]
    nw = q[0] - np.einsum("if,if->f", qv, wh)
    nv = qv + q[0] * wh
    nv += qv[_I1] * wh[_I2]
    nv -= qv[_I2] * wh[_I1]
    q[0] = nw
    q[1:] = nv
    q *= 1.0 / np.sqrt(np.einsum("af,af->f", q, q))


def battery_step(s: State, v: Vehicle, dt: float) -> None:
    """Update current, voltage (sag on the internal resistance and the polarisation element) and
    charge used, over dt."""
    shaft_w = (v.kq_eff * s.omega**3).sum(axis=0)
    v_oc = v.cells * cell_ocv(s.soc)
    # solve V = Voc - V_polar - R P/(eta V) - R I_av for V (quadratic), the physical root
    pe = shaft_w / v.eff
    b = v_oc - s.v_polar - v.batt_r * v.avionics_a
    disc = np.maximum(b * b - 4 * v.batt_r * pe, 0.0)
    s.voltage_v = 0.5 * (b + np.sqrt(disc))
    s.current_a = pe / s.voltage_v + v.avionics_a
    s.v_polar += (1.0 - np.exp(-dt / v.polar_tau_s)) * (s.current_a * v.polar_r - s.v_polar)
    s.used_mah += s.current_a * dt / 3.6
    s.soc = np.maximum(s.soc - s.current_a * dt / 3600.0 / v.capacity_ah, 0.0)


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """(4, ...) quaternion to (3, ...) roll, pitch, yaw (ZYX)."""
    w, x, y, z = q
    f32 = np.float32
    roll = np.arctan2((2 * (w * x + y * z)).astype(f32), (1 - 2 * (x * x + y * y)).astype(f32))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0).astype(f32))
    yaw = np.arctan2((2 * (w * z + x * y)).astype(f32), (1 - 2 * (y * y + z * z)).astype(f32))
    return np.stack([roll, pitch, yaw]).astype(np.float64)  # float32 trigonometry: 1e-7 rad


def quat_from_euler(roll: np.ndarray, pitch: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )
