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
        from monitor.frames import frame_by_name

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
        # fault factors in effect (R, F); the simulator updates them at onsets
        self.thrust_f = np.ones((r, f))
        self.torque_f = np.ones((r, f))
        self.speed_f = np.ones((r, f))
        self.imb_kgm = self.imb_base.copy()
        self.aero_imb = np.zeros((r, f))
        # derived, for the step
        self.inv_m = 1.0 / self.mass
        self.inv_i = 1.0 / self.inertia
        ix, iy, iz = self.inertia
        self.izy, self.ixz, self.iyx = iz - iy, ix - iz, iy - ix
        self.arms = np.stack([-np.ones((r, f)), -self.ry, self.rx])  # (3, R, F)
        self.spin_f = np.broadcast_to(self.spin, (r, f)).copy()
        self.update_faults()

    def update_faults(self) -> None:
        """Recompute the effective constants after a fault factor changed."""
        self.kt_eff = self.kt * self.thrust_f
        self.kq_eff = self.kq * self.torque_f
        self.speed_max = self.omega_max[None, :] * self.speed_f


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

    def rotation(self) -> tuple[np.ndarray, ...]:
        """Body-to-NED rotation matrix entries r00..r22 (each (F,))."""
        w, x, y, z = self.q
        xx, yy, zz = x * x, y * y, z * z
        xy, xz, yz, wx, wy, wz = x * y, x * z, y * z, w * x, w * y, w * z
        return (
            1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy),
        )  # fmt: skip


def physics_step(
    s: State, v: Vehicle, omega_ss: np.ndarray, wind_ned: np.ndarray, dt: float, alpha: np.ndarray
) -> None:
    """Advance all flights by dt. ``omega_ss`` (R, F): steady rotor speed the ESCs drive towards;
    ``alpha`` (R, F) = 1 - exp(-dt/tau)."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = s.rotation()
    ax, ay, az = s.vel[0] - wind_ned[0], s.vel[1] - wind_ned[1], s.vel[2] - wind_ned[2]
    ub = r00 * ax + r10 * ay + r20 * az  # airspeed in body axes
    vb = r01 * ax + r11 * ay + r21 * az
    wb = r02 * ax + r12 * ay + r22 * az
    # motors
    dom = (omega_ss - s.omega) * alpha
    s.omega += dom
    om = s.omega
    om2 = om * om
    thrust = v.kt_eff * om2
    thrust *= 1.0 + v.tl * (ub * ub + vb * vb)
    s.thrust_n = thrust
    s.omega_dot = dom
    s.omega_dot *= 1.0 / dt
    torque = v.kq_eff * om2
    torque += v.jr * s.omega_dot
    # imbalance: rotating in-plane force at the rotor phase (CCW from above = -angle in FRD);
    # float32 trigonometry (10x faster in numpy) is ample for a vibration phase
    s.phase -= v.spin * om * dt
    fimb = v.imb_kgm * om2
    fimb += v.aero_imb * thrust
    ph = s.phase.astype(np.float32)
    fxy_imb = np.einsum("rf,rf->f", fimb, np.cos(ph)), np.einsum("rf,rf->f", fimb, np.sin(ph))
    half_rho = 0.5 * v.rho
    drag_rotor = v.kd * np.add.reduce(om, axis=0)
    fx = fxy_imb[0] - drag_rotor * ub - half_rho * v.cda[0] * ub * np.abs(ub)
    fy = fxy_imb[1] - drag_rotor * vb - half_rho * v.cda[1] * vb * np.abs(vb)
    fzm = np.einsum("crf,rf->cf", v.arms, thrust)  # -sum T, roll and pitch moments
    fz = fzm[0] - half_rho * v.cda[2] * wb * np.abs(wb)
    mx, my = fzm[1], fzm[2]
    mz = np.einsum("rf,rf->f", v.spin_f, torque)
    s.om2_mean = np.add.reduce(om2, axis=0) * (1.0 / v.rotor_count)
    # rigid body
    p, q, r = s.w
    ix, iy, iz = v.inertia
    dp = (mx - v.izy * q * r) * v.inv_i[0]
    dq = (my - v.ixz * p * r) * v.inv_i[1]
    dr = (mz - v.iyx * p * q) * v.inv_i[2]
    fbx, fby, fbz = fx * v.inv_m, fy * v.inv_m, fz * v.inv_m
    an = r00 * fbx + r01 * fby + r02 * fbz
    ae = r10 * fbx + r11 * fby + r12 * fbz
    ad = r20 * fbx + r21 * fby + r22 * fbz + GRAVITY_MPS2
    vel, w = s.vel, s.w
    vel[0] += an * dt
    vel[1] += ae * dt
    vel[2] += ad * dt
    s.pos += vel * dt
    w[0] += dp * dt
    w[1] += dq * dt
    w[2] += dr * dt
    grounded = s.pos[2] >= 0.0
    s.grounded = grounded
    if grounded.any():
        s.pos[2] = np.where(grounded, 0.0, s.pos[2])
        g = grounded[None, :]
        s.vel = np.where(g, 0.0, s.vel)
        s.w = np.where(g, 0.0, s.w)
        an, ae, ad = (np.where(grounded, 0.0, x) for x in (an, ae, ad))
        fbx = np.where(grounded, -GRAVITY_MPS2 * r20, fbx)
        fby = np.where(grounded, -GRAVITY_MPS2 * r21, fby)
        fbz = np.where(grounded, -GRAVITY_MPS2 * r22, fbz)
    acc, sf = s.accel_ned, s.specific_force_b
    acc[0], acc[1], acc[2] = an, ae, ad
    sf[0], sf[1], sf[2] = fbx, fby, fbz
    # quaternion: q <- q + 0.5 q (x) (0, w) dt, renormalised
    hdt = 0.5 * dt
    p, q, r = s.w[0] * hdt, s.w[1] * hdt, s.w[2] * hdt
    qw, qx, qy, qz = s.q
    nw = qw - qx * p - qy * q - qz * r
    nx = qx + qw * p + qy * r - qz * q
    ny = qy + qw * q + qz * p - qx * r
    nz = qz + qw * r + qx * q - qy * p
    inv = 1.0 / np.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    s.q[0], s.q[1], s.q[2], s.q[3] = nw * inv, nx * inv, ny * inv, nz * inv


def battery_step(s: State, v: Vehicle, dt: float) -> None:
    """Update current, voltage (sag on the internal resistance) and charge used, over dt."""
    shaft_w = (v.kq_eff * s.omega**3).sum(axis=0)
    v_oc = v.cells * cell_ocv(s.soc)
    # solve V = Voc - R P/(eta V) - R I_av for V (quadratic), the physical root
    pe = shaft_w / v.eff
    b = v_oc - v.batt_r * v.avionics_a
    disc = np.maximum(b * b - 4 * v.batt_r * pe, 0.0)
    s.voltage_v = 0.5 * (b + np.sqrt(disc))
    s.current_a = pe / s.voltage_v + v.avionics_a
    s.used_mah += s.current_a * dt / 3.6
    s.soc = np.maximum(s.soc - s.current_a * dt / 3600.0 / v.capacity_ah, 0.0)


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """(4, ...) quaternion to (3, ...) roll, pitch, yaw (ZYX)."""
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.stack([roll, pitch, yaw])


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
