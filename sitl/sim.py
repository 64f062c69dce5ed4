"""The simulator's public API: ``simulate(specs) -> list[FlightTrace]``, the stepping ``Simulator``
the live vehicle uses, and ``FlightSpec`` (defined, with its checks, in ``sitl.spec``).

Rates: physics at ``physics_hz`` (a multiple of 400), attitude/rate controllers and mixer at 400 Hz,
position controllers, wind, battery and estimator at 100 Hz, trace rows at ``trace_hz``.
Each flight draws everything random from its own seed (streams: vehicle variation, mission, wind,
noise), so a flight's trace is the same whatever else is in the batch; the same specs give
bit-identical output.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Sequence
from dataclasses import replace
from typing import Any

import numpy as np

from monitor.errors import ConfigError
from monitor.logs.decode import EV_ARMED, EV_DISARMED
from monitor.pipeline.frames import frame_by_name, motor_function
from sitl.airframe import GRAVITY_MPS2, draw_variation
from sitl.control import Controller, Mixer, hover_trim, ratio_to_speed
from sitl.effects import (
    AirflowMoments,
    FrameVibration,
    TaperedBladeFaults,
    apply_asymmetry,
    apply_battery,
    draw_realism,
    pilot_offsets,
    pilot_table,
    vehicle_rng,
)
from sitl.faults import (
    MOTOR_KINDS,
    FaultModel,
    FaultSpec,
    MotorFaults,
    PhysicalFaults,
    RotorFactors,
    combine,
)
from sitl.mission import T_ARM_S, T_TAKEOFF_S, MissionTable, build_plan
from sitl.physics import CELL_V_MAX, State, Vehicle, battery_step, euler_from_quat, physics_step
from sitl.sensors import (
    EKF_CORES,
    NOISE_WINDOW_MAX,
    PHYS_NOISE,
    VIB_NOISE,
    Ekf,
    Imu,
    esc_rpm,
    noise_table,
)

# FlightSpec (defined with its checks in sitl.spec) stays part of this module's API (__all__)
from sitl.spec import CONTROL_HZ, NOISE_BLOCK_S, FlightSpec
from sitl.trace import FlightTrace
from sitl.wind import NOISE_DIMS, WindField

log = logging.getLogger(__name__)

SLOW_HZ = 100
SLOW_NOISE = NOISE_DIMS + EKF_CORES * 12
MODE_STABILIZE, MODE_AUTO, MODE_GUIDED, MODE_LAND = 0, 3, 4, 9
LAND_DETECT_S = 1.0

TRACE_FIELDS = tuple(
    (
        "pos_ned_m vel_ned_mps euler_rad rates_body_radps ekf_pos_ned_m ekf_vel_ned_mps "
        "ekf_euler_rad ekf_gyro_bias_radps des_euler_rad des_rates_radps rates_meas_radps "
        "rate_out gyro_radps accel_body_mps2 vibe_mps2 rotor_rpm esc_rpm pwm_us battery_v "
        "battery_a battery_mah armed"
    ).split()
)


def _batch_key(s: FlightSpec) -> tuple[Any, ...]:
    """What all flights of one batch share."""
    return (s.frame, s.physics_hz, s.trace_hz, s.gains, s.effects)


def _vehicle_rng(s: FlightSpec) -> np.random.Generator:
    """The realism draws of the vehicle: one drawn airframe's flights share them; flights of the
    reference airframe each draw their own (each is another build of the reference design)."""
    return vehicle_rng(s.seed, None if s.airframe is None else s.airframe.id)


class Simulator:
    """F flights stepped together. All specs must share frame, physics_hz and trace_hz."""

    def __init__(self, specs: Sequence[FlightSpec], record: bool = False):
        self._check_batch(specs)
        self.specs = list(specs)
        s0 = specs[0]
        self.flights = len(specs)
        self.frame = frame_by_name(s0.frame)
        self.rotor_count = self.frame.rotor_count
        self.physics_hz = s0.physics_hz
        self.trace_hz = s0.trace_hz
        self.dt = 1.0 / self.physics_hz
        self.gains = s0.gains
        self.effects = s0.effects
        self.step_count = 0
        self._rngs = [[np.random.default_rng([s.seed, k, 0x51]) for k in range(4)] for s in specs]
        self._draw_flights()
        self._build_vehicle()
        self._build_sensors()
        self._build_control()
        self._init_phases()
        self._init_noise()
        self.record = record
        # a function t -> (pos (3, F), vel (3, F), acc (3, F), yaw (F,)) that replaces the mission's
        # reference (for step responses and a live vehicle taking guided commands)
        self.reference_override: Callable[[float], tuple[np.ndarray, ...]] | None = None
        self._bufs: dict[str, np.ndarray] = {}  # field -> (ticks, ..., F), preallocated
        self._ticks = 0
        self._capacity = int(round(max(x.duration_s for x in specs) * self.trace_hz)) + 1
        self._slow_tick()  # estimator and controller outputs valid before the first step
        self._trace_tick()

    @staticmethod
    def _check_batch(specs: Sequence[FlightSpec]) -> None:
        if not specs:
            raise ConfigError("simulate: no flights given")
        for s in specs:
            s.check()
        key = _batch_key(specs[0])
        if any(_batch_key(s) != key for s in specs):
            raise ConfigError(
                "Simulator: all flights of one batch need the same frame, rates, gains and effects"
            )

    def _draw_flights(self) -> None:
        """Per-flight variation, airframes, missions and realism draws (``sitl.effects``)."""
        specs = self.specs
        self.variation = [
            draw_variation(rr[0], s.cg_spread_m) for rr, s in zip(self._rngs, specs, strict=True)
        ]
        self.airframes = [s.airframe_params() for s in specs]
        plans = [
            build_plan(s.mission, s.duration_s, rr[1])
            for s, rr in zip(specs, self._rngs, strict=True)
        ]
        self.mission = MissionTable(plans)
        self.realism = [
            draw_realism(
                np.random.default_rng([s.seed, 4, 0x51]),
                _vehicle_rng(s),
                s.effects,
                self.rotor_count,
                s.duration_s,
            )
            for s in specs
        ]

    def _build_vehicle(self) -> None:
        va, r = self.variation, self.rotor_count
        cg = (
            np.array([x.cg_shift_m for x in va]).T
            + np.array([d.cg_offset_m for d in self.realism]).T
        )
        self.vehicle = v = Vehicle(
            self.airframes,
            payload_scale=np.array([x.payload_scale for x in va]),
            cg_shift_m=cg,
            rho=np.array([x.rho_kgm3 for x in va]),
            battery_r_scale=np.array([x.battery_r_scale for x in va]),
        )
        apply_asymmetry(v, self.realism, self.airframes)
        apply_battery(v, self.realism)
        yaw0 = self.mission.heading
        phase0 = np.stack([rr[0].uniform(0, 2 * math.pi, r) for rr in self._rngs], axis=-1)
        self.state = State(v, yaw0, np.array([x.soc0 for x in va]), phase0)
        self.wind = WindField(
            [s.wind for s in self.specs],
            [rr[2] for rr in self._rngs],
            max(s.duration_s for s in self.specs),
        )
        self.alpha = 1.0 - np.exp(-self.dt / v.tau)
        self.omega_ss = np.zeros((r, self.flights))

    def _build_sensors(self) -> None:
        v, f = self.vehicle, self.flights
        rngs = self._rngs
        gyro_bias = np.stack([rr[0].normal(0, 0.002, 3) for rr in rngs], axis=-1)
        accel_bias = np.stack([rr[0].normal(0, 0.05, 3) for rr in rngs], axis=-1)
        ekf_init = np.stack([rr[0].standard_normal((EKF_CORES, 12)) for rr in rngs], axis=-1)
        self.omega_hover = np.sqrt(v.mass * GRAVITY_MPS2 / v.kt.sum(axis=0))
        noise_scale = np.array([x.noise_scale for x in self.variation])
        self.imu = Imu(f, self.physics_hz, noise_scale, gyro_bias, accel_bias, self.omega_hover)
        self.ekf = Ekf(f, noise_scale, SLOW_HZ, ekf_init)
        self.vibration: FrameVibration | None = None
        if self.effects.vibration:
            self.vibration = FrameVibration(self.realism, self.dt, self.rotor_count)
            self.imu.svib = np.zeros(f)  # the frame's vibration replaces the broadband term
            self.imu.filter_accel = True
            self._inv_thrust_share = self.rotor_count / (v.mass * GRAVITY_MPS2)
        self.airflow: AirflowMoments | None = None
        if self.effects.airflow:
            self.airflow = AirflowMoments(self.realism, v, self.airframes, 1.0 / SLOW_HZ)
        if self.effects.estimator:
            self.ekf.fast_sigma = np.array([d.ekf_vel_fast_mps for d in self.realism], np.float32)
            self._core_corr = np.array([d.ekf_core_corr for d in self.realism])

    def _build_control(self) -> None:
        v, g, m = self.vehicle, self.gains, self.frame.motors
        hover_thrust = v.mass * GRAVITY_MPS2 / (v.kt * v.omega_max[None, :] ** 2).sum(axis=0)
        self.mixer = Mixer(
            np.array([x.roll for x in m]),
            np.array([x.pitch for x in m]),
            np.array([x.yaw for x in m]),
            g,
        )
        self.ctrl = Controller(self.flights, self.mixer, g, hover_thrust, self.mission.heading)
        self._blades = np.array([a.blades for a in self.airframes], float)
        rz = self.realism
        if self.effects.vibration:
            self.ctrl.rate_scale = tuple(  # type: ignore[assignment]
                np.array([[getattr(d, k)] * 3 for d in rz]).T
                for k in ("rate_p_scale", "rate_i_scale", "rate_d_scale")
            )
        if self.effects.battery:
            self.ctrl.compensate = np.array([d.compensation for d in rz])
        self._esc_ratio_offset: np.ndarray | None = None
        if self.effects.asymmetry:  # an ESC offset of o us reads the output o us low
            scale = (g.pwm_max - g.pwm_min) * (g.spin_max - g.spin_min)
            self._esc_ratio_offset = np.array([d.esc_offset_us for d in rz]).T / scale
        # stick activity on the hover flights only: the pilot holds position there
        self._pilot_idx = np.flatnonzero([s.mission == "hover" for s in self.specs])
        self._pilot = (
            pilot_table([rz[i] for i in self._pilot_idx])
            if self.effects.pilot and self._pilot_idx.size
            else None
        )

    def _init_phases(self) -> None:
        f = self.flights
        self.armed = np.zeros(f, bool)
        self.disarmed_for_good = np.zeros(f, bool)
        self.grounded_s = np.zeros(f)
        self._land_mode = np.zeros(f, bool)
        self.events: list[list[tuple[float, int]]] = [[] for _ in self.specs]
        self.modes: list[list[tuple[float, int]]] = [[(0.0, MODE_STABILIZE)] for _ in self.specs]
        # faults, applied at their onsets
        self._model: FaultModel = TaperedBladeFaults() if self.effects.cut else PhysicalFaults()
        self._pending: list[tuple[float, int, FaultSpec]] = sorted(
            ((fs.onset_s, i, fs) for i, s in enumerate(self.specs) for fs in s.faults),
            key=lambda x: (x[0], x[1]),
        )
        self.faults: list[list[FaultSpec]] = [list(s.faults) for s in self.specs]
        # dead / forced / stuck / intermittent motors (sitl.faults)
        self.motor_faults = MotorFaults(self.rotor_count, self.flights)

    def _init_noise(self) -> None:
        f, r = self.flights, self.rotor_count
        self._n_phys = PHYS_NOISE + (VIB_NOISE if self.vibration is not None else 0)
        self._n_slow = SLOW_NOISE + (EKF_CORES * 3 if self.effects.estimator else 0)
        self._airflow_noise = self._n_slow
        self._n_slow += 3 if self.airflow is not None else 0
        self._phys_noise = np.zeros((0, self._n_phys, f))
        self._slow_noise = np.zeros((0, self._n_slow, f))
        self._trace_noise = np.zeros((0, r + 2, f))
        self._block_start = -1
        self.ekf_pos = np.zeros((EKF_CORES, 3, f))
        self.ekf_vel = np.zeros((EKF_CORES, 3, f))
        self.ekf_euler = np.zeros((EKF_CORES, 3, f))
        self.ekf_gbias = np.zeros((EKF_CORES, 3, f))
        self.esc = np.zeros((r, f))
        self.batt_meas = np.zeros((2, f))

    # ------------------------------------------------------------------ public
    @property
    def t_s(self) -> float:
        return self.step_count * self.dt

    def set_fault(self, flight: int, fault: FaultSpec) -> None:
        """Inject a fault at run time (at ``fault.onset_s``, or now if that has passed)."""
        fault.check(self.rotor_count)
        onset = max(fault.onset_s, self.t_s)
        fault = replace(fault, onset_s=round(onset, 6))
        self.faults[flight].append(fault)
        self._pending.append((onset, flight, fault))
        self._pending.sort(key=lambda x: (x[0], x[1]))
        self._apply_faults()

    def step(self, n: int = 1) -> None:
        spc = self.physics_hz // CONTROL_HZ
        sps = self.physics_hz // SLOW_HZ
        spt = self.physics_hz // self.trace_hz
        st, v, c, imu = self.state, self.vehicle, self.ctrl, self.imu
        dt = self.dt
        dtc = 1.0 / CONTROL_HZ
        for _ in range(n):
            k = self.step_count
            noise = self._phys_noise[k - self._block_start * self.physics_hz * NOISE_BLOCK_S]
            vib = None
            if self.vibration is not None:
                load = st.thrust_n * self._inv_thrust_share
                vib = self.vibration.step(st.cos_phase, load, noise[PHYS_NOISE:])
            imu.sample(st.w, st.specific_force_b, st.om2_mean, noise, vib)
            if k % spc == 0:
                flying = self._flying
                integ = flying & ~st.grounded
                c.attitude_rate(self._q_estimate(), imu.gyro, flying, integ, dtc)
                vn = st.voltage_v * v.inv_v_max
                ratio = c.motors(vn, self.armed, flying, dtc)
                if self._esc_ratio_offset is not None:
                    ratio = np.maximum(ratio - self._esc_ratio_offset, 0.0)
                self.omega_ss = ratio_to_speed(
                    ratio, vn, v.speed_max, self.armed, flying, self.gains, self.effects.idle
                )
                self.motor_faults.apply(self.t_s, self.omega_ss)
            physics_step(st, v, self.omega_ss, self.wind.wind_ned, dt, self.alpha)
            self.step_count = k = k + 1
            if k % sps == 0:
                self._slow_tick()
            if k % spt == 0:
                self._trace_tick()

    def snapshot(self) -> dict[str, np.ndarray]:
        """The current values of every FlightTrace field, flight first: (F, ...) (copies)."""
        return {k: np.moveaxis(np.array(x, copy=True), -1, 0) for k, x in self._row().items()}

    def traces(self) -> list[FlightTrace]:
        """The recorded flights (``record=True``), each cut at its own duration."""
        if not self.record:
            raise ConfigError("Simulator: traces() needs record=True")
        bufs = {k: b[: self._ticks] for k, b in self._bufs.items()}  # (n, ..., F)
        out = []
        for i, s in enumerate(self.specs):
            n = min(int(round(s.duration_s * self.trace_hz)) + 1, bufs["armed"].shape[0])
            d: dict[str, Any] = {}
            for key, b in bufs.items():
                a = b[:n, ..., i]
                if key.startswith("ekf_"):
                    a = np.moveaxis(a, 0, 1)  # (cores, n, 3)
                d[key] = np.ascontiguousarray(a)
            d["armed"] = d["armed"].astype(bool)
            t_end = s.duration_s
            out.append(
                FlightTrace(
                    frame=s.frame,
                    rate_hz=float(self.trace_hz),
                    t_s=np.arange(n) / self.trace_hz,
                    events=[e for e in self.events[i] if e[0] <= t_end],
                    modes=[m for m in self.modes[i] if m[0] <= t_end],
                    params=self.params(i),
                    label=self.label(i),
                    **d,
                )
            )
        return out

    def params(self, i: int) -> dict[str, float]:
        p: dict[str, float] = {
            "FRAME_CLASS": self.frame.frame_class,
            "FRAME_TYPE": self.frame.frame_type,
        }
        for n in range(1, self.rotor_count + 1):
            p[f"SERVO{n}_FUNCTION"] = motor_function(n)
        p.update(self.gains.params())
        v = self.vehicle
        p["MOT_THST_HOVER"] = round(float(self.ctrl.hover_thr[i]), 4)
        p["MOT_BAT_VOLT_MAX"] = float(v.v_max[i])
        p["MOT_BAT_VOLT_MIN"] = float(v.cells[i] * 3.3)
        p["BATT_CAPACITY"] = float(round(v.capacity_ah[i] * 1000))
        p["BATT_MONITOR"] = 4.0
        p["SCHED_LOOP_RATE"] = float(CONTROL_HZ)
        return self._realism_params(i, p)

    def _realism_params(self, i: int, p: dict[str, float]) -> dict[str, float]:
        """The vehicle's own tune and battery settings in its PARM records."""
        d = self.realism[i]
        if self.effects.vibration:
            for ax, n in (("RLL", 0), ("PIT", 1)):
                p[f"ATC_RAT_{ax}_P"] = round(self.gains.rate_p[n] * d.rate_p_scale, 4)
                p[f"ATC_RAT_{ax}_I"] = round(self.gains.rate_i[n] * d.rate_i_scale, 4)
                p[f"ATC_RAT_{ax}_D"] = round(self.gains.rate_d[n] * d.rate_d_scale, 5)
        if self.effects.battery and not d.compensation:
            p["MOT_BAT_VOLT_MAX"] = 0.0
            p["MOT_BAT_VOLT_MIN"] = 0.0
        return p

    def label(self, i: int) -> dict[str, Any]:
        s = self.specs[i]
        return {
            "frame": s.frame,
            "rotor_count": self.rotor_count,
            "faults": [
                fs.label() for fs in sorted(self.faults[i], key=lambda x: (x.onset_s, x.rotor))
            ],
            "seed": s.seed,
            "mission": s.mission,
            "wind": s.wind,
            "duration_s": s.duration_s,
            "physics_hz": s.physics_hz,
            "airframe": self.airframes[i].to_dict(),
            "flight": {
                **self.variation[i].__dict__,
                "cg_shift_m": list(self.variation[i].cg_shift_m),
                "wind_mean_ned_mps": [round(float(x), 4) for x in self.wind.mean_ned[:, i]],
            },
            "realism": self.realism[i].to_label(),
        }

    # ------------------------------------------------------------------ internals
    @property
    def _flying(self) -> np.ndarray:
        return self.armed & (self.t_s >= T_TAKEOFF_S)

    def _refill_noise(self, block: int) -> None:
        """The next second of standard normal noise for every flight, from the shared noise table
        at offsets drawn from the flight's own generator (see ``sitl.sensors.noise_table``)."""
        ph = self.physics_hz * NOISE_BLOCK_S * self._n_phys
        sl = SLOW_HZ * NOISE_BLOCK_S * self._n_slow
        tr = self.trace_hz * NOISE_BLOCK_S * (self.rotor_count + 2)
        n = ph + sl + tr
        table = noise_table()
        if n > NOISE_WINDOW_MAX:
            raise ConfigError(f"physics_hz: {self.physics_hz} too high for the noise table")
        high = table.size - NOISE_WINDOW_MAX
        offs = np.array([rr[3].integers(0, high, 2) for rr in self._rngs])  # (F, 2)
        windows = np.lib.stride_tricks.sliding_window_view(table, n)
        buf = windows[offs[:, 0]] + windows[offs[:, 1]]  # (F, n): two independent windows
        buf *= np.float32(math.sqrt(0.5))
        f = self.flights
        # slow-rate noise first, so that it does not depend on the physics rate
        self._slow_noise = buf[:, :sl].reshape(f, -1, self._n_slow).transpose(1, 2, 0)
        self._trace_noise = (
            buf[:, sl : sl + tr].reshape(f, -1, self.rotor_count + 2).transpose(1, 2, 0)
        )
        self._phys_noise = buf[:, sl + tr :].reshape(f, -1, self._n_phys).transpose(1, 2, 0)
        self._block_start = block
        # keep rotor phases small so their float32 cosines stay accurate
        np.remainder(self.state.phase, 2 * math.pi, out=self.state.phase)

    def _ensure_noise(self) -> None:
        block = self.step_count // (self.physics_hz * NOISE_BLOCK_S)
        if block != self._block_start:
            self._refill_noise(block)

    def _apply_faults(self) -> None:
        t = self.t_s + 1e-9
        changed = False
        while self._pending and self._pending[0][0] <= t:
            _, i, fs = self._pending.pop(0)
            if fs.kind in MOTOR_KINDS:
                self._start_motor_fault(i, fs)
                continue
            af = self.airframes[i]
            rf = self._model.factors(fs, af.blades, af.blade_mass_kg, af.prop_d_m / 2)
            j = fs.rotor - 1
            v = self.vehicle
            cur = RotorFactors(
                v.thrust_f[j, i],
                v.torque_f[j, i],
                v.speed_f[j, i],
                v.imb_kgm[j, i] - v.imb_base[j, i],
                v.aero_imb[j, i],
            )
            new = combine(cur, rf)
            v.thrust_f[j, i], v.torque_f[j, i], v.speed_f[j, i] = new.thrust, new.torque, new.speed
            v.imb_kgm[j, i] = v.imb_base[j, i] + new.imbalance_kgm
            v.aero_imb[j, i] = new.aero_imbalance
            changed = True
        if changed:
            self.vehicle.update_faults()
            log.debug("faults applied at t=%.3f", self.t_s)

    def _start_motor_fault(self, i: int, fs: FaultSpec) -> None:
        g, j = self.gains, fs.rotor - 1
        act = (fs.pwm_us - g.pwm_min) / (g.pwm_max - g.pwm_min)  # the forced output's speed
        vn = self.state.voltage_v[i] * self.vehicle.inv_v_max[i]
        if act < g.spin_arm:
            speed = 0.0
        else:
            ratio = np.clip((act - g.spin_min) / (g.spin_max - g.spin_min), 0.0, 1.0)
            speed = float(
                ratio_to_speed(
                    np.array(ratio),
                    vn,
                    self.vehicle.speed_max[j, i],
                    np.array(True),
                    np.array(True),
                    g,
                    self.effects.idle,
                )
            )
        omega = float(self.state.omega[j, i])
        self.motor_faults.start(i, fs, self.t_s, omega, speed, self.specs[i].seed)
        log.debug("motor fault %s on rotor %d at t=%.3f", fs.kind, fs.rotor, self.t_s)

    def _update_phases(self) -> None:
        t = self.t_s
        st = self.state
        arm_now = (t >= T_ARM_S) & ~self.armed & ~self.disarmed_for_good
        if arm_now.any():
            for i in np.flatnonzero(arm_now):
                self.events[i].append((round(t, 6), EV_ARMED))
                mode = MODE_GUIDED if self.specs[i].mission in ("hover", "paper") else MODE_AUTO
                self.modes[i].append((round(t - 0.5, 6), mode))
                self.modes[i].sort()
            self.armed |= arm_now
        landing = t >= self.mission.land_start_s
        new_land = landing & self.armed & ~self._land_mode
        for i in np.flatnonzero(new_land):
            self.modes[i].append((round(t, 6), MODE_LAND))
        self._land_mode |= new_land
        on_ground = landing & st.grounded & self.armed
        self.grounded_s = np.where(on_ground, self.grounded_s + 1.0 / SLOW_HZ, 0.0)
        done = self.grounded_s >= LAND_DETECT_S
        if done.any():
            for i in np.flatnonzero(done):
                self.events[i].append((round(t, 6), EV_DISARMED))
            self.armed &= ~done
            self.disarmed_for_good |= done
            self.grounded_s[done] = 0.0

    def _q_estimate(self) -> np.ndarray:
        """EKF core 0's attitude: the true quaternion times the core's small error rotation."""
        return np.einsum("abf,bf->af", self._q_err_right, self.state.q)

    def _slow_tick(self) -> None:
        """100 Hz: faults, phases, wind, battery, estimator, mission and position control."""
        self._ensure_noise()
        self._apply_faults()
        self._update_phases()
        k = self.step_count - self._block_start * self.physics_hz * NOISE_BLOCK_S
        ks = k * SLOW_HZ // self.physics_hz
        sn = self._slow_noise[ks]
        t = self.t_s
        dts = 1.0 / SLOW_HZ
        self.wind.step(t, dts, sn[:NOISE_DIMS])
        st, v = self.state, self.vehicle
        if self.ctrl.notch is not None:  # its centre follows the blade-pass frequency
            blade_hz = st.omega.mean(axis=0) * self._blades / (2 * math.pi)
            self.ctrl.notch.set_center(blade_hz, 1.0 / CONTROL_HZ)
        if self.airflow is not None:
            a = self._airflow_noise
            v.ext_moment = self.airflow.step(sn[a : a + 3], self._flying & ~st.grounded)
        battery_step(st, v, dts)
        self._estimator_step(sn)
        e = self.ekf.err  # (C, 12, F)
        eul = euler_from_quat(st.q)
        self.ekf_pos = st.pos[None] + e[:, 0:3]
        self.ekf_vel = st.vel[None] + e[:, 3:6] + self.ekf.fast
        self.ekf_euler = eul[None] + e[:, 6:9]
        yaw = self.ekf_euler[:, 2]
        yaw -= (2 * math.pi) * np.rint(yaw * (0.5 / math.pi))
        self.ekf_gbias = self.imu.gyro_bias[None] + e[:, 9:12]
        half = 0.5 * e[0, 6:9]  # core 0's attitude error as a small body rotation
        ew = np.sqrt(1.0 - (half * half).sum(axis=0))
        ex, ey, ez = half
        # right multiplication by (ew, ex, ey, ez) as a matrix, (4, 4, F)
        self._q_err_right = np.stack(
            [
                np.stack([ew, -ex, -ey, -ez]),
                np.stack([ex, ew, ez, -ey]),
                np.stack([ey, -ez, ew, ex]),
                np.stack([ez, ey, -ex, ew]),
            ]
        )
        if self.reference_override is not None:
            ref_pos, ref_vel, ref_acc, ref_yaw = self.reference_override(t)
        else:
            ref_pos, ref_vel, ref_acc, ref_yaw = self.mission.reference(t)
            if self._pilot is not None:
                ref_pos, ref_vel, ref_yaw = pilot_offsets(
                    self._pilot, t, self._pilot_idx, ref_pos, ref_vel, ref_yaw
                )
        flying = self._flying
        accel_meas = self._accel_estimate()
        self.ctrl.position(
            ref_pos,
            ref_vel,
            ref_acc,
            ref_yaw,
            self.ekf_pos[0],
            self.ekf_vel[0],
            accel_meas,
            self.ekf_euler[0],
            flying,
            flying & ~st.grounded,
            dts,
        )

    def _accel_estimate(self) -> np.ndarray:
        """The EKF's earth-frame acceleration (bias-corrected): the truth, plus, with frame
        vibration, what of it passes the accelerometer filter (the vertical loop feels it)."""
        st = self.state
        if self.vibration is None:
            return st.accel_ned
        err_b = self.imu.accel - st.specific_force_b - self.imu.accel_bias
        return st.accel_ned + np.einsum("ijf,jf->if", st.rotation_matrix(), err_b)

    def _estimator_step(self, sn: np.ndarray) -> None:
        """The EKF cores' errors, one slow tick (``sn``: the tick's standard normals). With the
        estimator effect, core 1's noise shares ``ekf_core_corr`` of core 0's (both fuse the same
        GPS and barometer) and a fast velocity error is added."""
        f = self.flights
        base = sn[NOISE_DIMS : NOISE_DIMS + EKF_CORES * 12]
        noise = base.reshape(12, EKF_CORES, f).transpose(1, 0, 2)
        if not self.effects.estimator:
            self.ekf.step(noise)
            return
        fast = sn[SLOW_NOISE : SLOW_NOISE + EKF_CORES * 3].reshape(EKF_CORES, 3, f)
        rho = self._core_corr
        mixed = noise.copy()
        mixed[1] = rho * noise[0] + np.sqrt(1 - rho**2) * noise[1]
        fast_mixed = fast.copy()
        fast_mixed[1] = rho * fast[0] + np.sqrt(1 - rho**2) * fast[1]
        self.ekf.step(mixed, fast_mixed)

    def _trace_tick(self) -> None:
        k = self.step_count - self._block_start * self.physics_hz * NOISE_BLOCK_S
        kt = k * self.trace_hz // self.physics_hz
        tn = self._trace_noise[kt]
        st = self.state
        rpm = st.omega * (60.0 / (2 * math.pi))
        self.esc = esc_rpm(rpm, tn[: self.rotor_count], st.omega > 1.0)
        self.batt_meas = np.stack([st.voltage_v + 0.01 * tn[-2], st.current_a + 0.05 * tn[-1]])
        if self.record:
            row = self._row()
            if not self._bufs:
                self._bufs = {k: np.empty((self._capacity, *np.shape(v))) for k, v in row.items()}
            if self._ticks == self._capacity:  # stepped past the longest flight: grow
                self._capacity *= 2
                for k, b in self._bufs.items():
                    grown = np.empty((self._capacity, *b.shape[1:]))
                    grown[: self._ticks] = b[: self._ticks]
                    self._bufs[k] = grown
            for key, val in row.items():
                self._bufs[key][self._ticks] = val
            self._ticks += 1

    def _row(self) -> dict[str, np.ndarray]:
        st, c, imu = self.state, self.ctrl, self.imu
        g = self.gains
        return {
            "pos_ned_m": st.pos,
            "vel_ned_mps": st.vel,
            "euler_rad": euler_from_quat(st.q),
            "rates_body_radps": st.w,
            "ekf_pos_ned_m": self.ekf_pos,
            "ekf_vel_ned_mps": self.ekf_vel,
            "ekf_euler_rad": self.ekf_euler,
            "ekf_gyro_bias_radps": self.ekf_gbias,
            "des_euler_rad": c.shaped,
            "des_rates_radps": c.rate_target,
            "rates_meas_radps": c.gyro_f,
            "rate_out": c.out,
            "gyro_radps": imu.gyro,
            "accel_body_mps2": imu.accel,
            "vibe_mps2": imu.vibe,
            "rotor_rpm": st.omega * (60.0 / (2 * math.pi)),
            "esc_rpm": self.esc,
            "pwm_us": self.motor_faults.outputs(
                g.pwm_min + (g.pwm_max - g.pwm_min) * c.actuator_now(self.armed, self._flying)
            ),
            "battery_v": self.batt_meas[0],
            "battery_a": self.batt_meas[1],
            "battery_mah": st.used_mah,
            "armed": self.armed.astype(np.float64),
        }

    # ------------------------------------------------------------------ analysis
    def hover_trim(self, i: int) -> dict[str, np.ndarray]:
        """The analytic hover solution of flight i with the faults now in effect
        (``sitl.control.hover_trim``) at its present battery voltage."""
        v = self.vehicle.flight(i)
        return hover_trim(v, self.mixer, self.gains, float(self.state.voltage_v[i] / v["v_max"]))


def simulate(specs: Sequence[FlightSpec]) -> list[FlightTrace]:
    """Fly every spec to its duration; flights are batched by (frame, rates, gains)."""
    specs = list(specs)
    groups: dict[tuple[Any, ...], list[int]] = {}
    for i, s in enumerate(specs):
        s.check()
        groups.setdefault(_batch_key(s), []).append(i)
    out: list[FlightTrace | None] = [None] * len(specs)
    for idx in groups.values():
        sim = Simulator([specs[i] for i in idx], record=True)
        steps = int(round(max(specs[i].duration_s for i in idx) * sim.physics_hz))
        sim.step(steps)
        for i, tr in zip(idx, sim.traces(), strict=True):
            out[i] = tr
    return [t for t in out if t is not None]


__all__ = ["CELL_V_MAX", "FlightSpec", "Simulator", "simulate"]
