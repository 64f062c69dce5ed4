"""Write a simulated flight as an ArduCopter DataFlash ``.bin`` log, in current (4.5-4.7) layouts.

The encoder is ``monitor.logs.dataflash.DataFlashWriter`` (one format-character table in the project);
the ArduCopter 4.7 message layouts and logged parameters are in ``sitl.dflayouts``; this module
owns the logging rates and the mapping from a ``sitl.trace.FlightTrace`` to records.

Default rates are ArduPilot's defaults (``LogRates``): ATT, RATE, XKF1 and XKF4 (per core, two
cores), ESC (per instance), RCOU, VIBE and BAT at 10 Hz, IMU at 25 Hz; ``LogRates.fast()`` logs
everything at the trace rate (ATT/RATE/IMU fast logging). Records are written in time order, as
the firmware writes them: each rate picks the trace samples where ``floor(t_s * hz)`` advances,
so a log written chunk by chunk (``LogWriter`` in ``fdi-sitl fly``) equals one written at once.

Log time: ``TimeUS = start_us + t_s * 1e6``; the first records (UNIT, MULT, FMTU, PARM, MSG) are
at ``t_s = 0``, so log time and ``FlightTrace.t_s`` (and the label's ``onset_s``) agree.
"""

from __future__ import annotations

import io
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.logs.dataflash import DataFlashWriter
from monitor.logs.decode import EV_ARMED, EV_DISARMED
from monitor.pipeline.frames import frame_by_name
from sitl.dflayouts import LAYOUTS, PARAM_DEFAULTS, frame_message, log_params
from sitl.trace import FlightTrace

FIRMWARE = "ArduCopter V4.5.7 (fdi-sitl simulated)"
START_US = 20_000_000  # the log starts 20 s after boot, as a log that starts at power-up does
EKF_CORES = 2
Array = npt.NDArray[np.float64]


# Microsecond offsets within a logging tick: the firmware writes these one after another.
_OFFSET_US = {"ATT": 0, "RATE": 40, "XKF1": 900, "XKF4": 960, "ESC": 1500, "RCOU": 1800,
              "BAT": 2100, "IMU": 300, "VIBE": 2400}  # fmt: skip


@dataclass(frozen=True)
class LogRates:
    """Logging rates in Hz (ArduCopter defaults); each at most the trace rate."""

    att_hz: float = 10.0
    rate_hz: float = 10.0
    xkf_hz: float = 10.0  # XKF1 and XKF4, per core
    esc_hz: float = 10.0  # per instance
    rcou_hz: float = 10.0
    bat_hz: float = 10.0
    imu_hz: float = 25.0
    vibe_hz: float = 10.0

    @staticmethod
    def fast(trace_rate_hz: float = 100.0) -> LogRates:
        """ATT/RATE/IMU fast logging and every other stream at the trace rate."""
        r = float(trace_rate_hz)
        return LogRates(r, r, r, r, r, r, r, r)


def _deg(x: Array) -> Array:
    return np.degrees(x)


def _heading(x: Array) -> Array:
    return np.mod(np.degrees(x), 360.0)


@dataclass
class _Block:
    name: str
    time_us: npt.NDArray[np.int64]
    columns: dict[str, Any]


@dataclass
class _Carry:
    """State carried between chunks so that chunked writing equals writing at once."""

    last_tick: dict[str, int] = field(default_factory=dict)
    last_t_s: float | None = None
    last_vd: float | None = None
    energy_wh: float = 0.0
    esc_mah: Array | None = None
    armed: bool = False
    events: set[tuple[float, int]] = field(default_factory=set)
    modes: set[tuple[float, int]] = field(default_factory=set)


class LogWriter:
    """An ArduCopter DataFlash log being written: header first, then trace chunks in time order.

    ``write_trace`` takes a whole FlightTrace or consecutive chunks of one; ``message``,
    ``named_value``, ``event`` and ``mode`` queue single records that go out, in time order, with
    the next chunk (or at ``close``).
    """

    def __init__(
        self,
        path: str | Path,
        frame: str,
        params: Mapping[str, float] | None = None,
        rates: LogRates | None = None,
        firmware: str = FIRMWARE,
        start_us: int = START_US,
    ) -> None:
        self.path = Path(path)
        self.frame = frame_by_name(frame)
        self.rates = rates or LogRates()
        self.start_us = int(start_us)
        self._buf = io.BytesIO()
        self._w = DataFlashWriter(self._buf, start_time_us=self.start_us)
        self._len: dict[str, int] = {}
        for lay in LAYOUTS.values():
            f = self._w.add_format(
                lay.type_id, lay.name, lay.fmt, lay.columns, lay.units, lay.mults
            )
            self._len[lay.name] = f.length
        self._fh = self.path.open("wb")
        self._fh.write(self._take())
        self._carry = _Carry(esc_mah=np.zeros(self.frame.rotor_count))
        self._pending: list[_Block] = []
        self.records = 0
        self._closed = False
        p = log_params(self.frame, params)
        self._queue("PARM", [0.0] * len(p), Name=list(p), Value=list(p.values()),
                    Default=[PARAM_DEFAULTS.get(k, v) for k, v in p.items()])  # fmt: skip
        boot = [firmware, "fdi-sitl: simulated vehicle (no flight hardware)",
                f"RCOut: PWM:1-{self.frame.rotor_count}", frame_message(self.frame)]  # fmt: skip
        self._queue("MSG", [0.0] * len(boot), Message=boot)

    # -- single records ---------------------------------------------------------------------
    def _queue(self, name: str, t_s: Iterable[float], **cols: Any) -> None:
        t = np.asarray(list(t_s), dtype=np.float64)
        self._pending.append(_Block(name, self._us(t), dict(cols)))

    def message(self, t_s: float, text: str) -> None:
        """A MSG record (text cut to 64 bytes, as the firmware does)."""
        self._queue("MSG", [t_s], Message=[text.encode("utf-8")[:64].decode("utf-8", "ignore")])

    def named_value(self, t_s: float, name: str, value: float) -> None:
        """An NVF record (a NAMED_VALUE_FLOAT's name and value)."""
        self._queue("NVF", [t_s], Name=[name[:16]], Value=[float(value)])

    def event(self, t_s: float, ev_id: int) -> None:
        self._queue("EV", [t_s], Id=[int(ev_id)])

    def mode(self, t_s: float, mode_num: int, reason: int = 0) -> None:
        self._queue("MODE", [t_s], Mode=[int(mode_num)], ModeNum=[int(mode_num)], Rsn=[reason])

    def _us(self, t_s: Array) -> npt.NDArray[np.int64]:
        return self.start_us + np.rint(t_s * 1e6).astype(np.int64)

    # -- trace chunks -----------------------------------------------------------------------
    def _pick(self, t_s: Array, hz: float, stream: str) -> npt.NDArray[np.intp]:
        """Indices where floor(t * hz) advances (carried across chunks, per stream)."""
        k = np.floor(t_s * hz + 1e-6).astype(np.int64)
        prev = np.concatenate([[self._carry.last_tick.get(stream, -(2**62))], k[:-1]])
        if len(k):
            self._carry.last_tick[stream] = int(k[-1])
        return np.flatnonzero(k > prev)

    def write_trace(self, tr: FlightTrace) -> None:
        """Append a trace (or the next chunk of one): all its streams, in time order."""
        if self._closed:
            raise ValueError(f"{self.path}: log already closed")
        n = len(tr.t_s)
        if n == 0:
            return
        t = np.asarray(tr.t_s, dtype=np.float64)
        c, r = self._carry, self.rates
        dt = np.diff(np.concatenate([[t[0] if c.last_t_s is None else c.last_t_s], t]))
        if c.last_t_s is None:
            dt[0] = 1.0 / tr.rate_hz
        self._armed_records(t, np.asarray(tr.armed, dtype=bool))
        # events and modes up to this chunk's end, each once; one learnt late (a live source
        # may add it after its time) is logged at the end of what was already written
        done = -math.inf if c.last_t_s is None else c.last_t_s
        for ts, ev in tr.events:
            if ts <= t[-1] and (ts, ev) not in c.events and ev not in (EV_ARMED, EV_DISARMED):
                c.events.add((ts, ev))
                self.event(max(ts, done), ev)
        for ts, mode in tr.modes:
            if ts <= t[-1] and (ts, mode) not in c.modes:
                c.modes.add((ts, mode))
                self.mode(max(ts, done), mode)
        blocks = self._pending
        self._pending = []
        # vertical acceleration (up, cm/s/s) from the EKF velocity, carried across chunks
        vd = tr.ekf_vel_ned_mps[0, :, 2]
        vd_prev = np.concatenate([[vd[0] if c.last_vd is None else c.last_vd], vd[:-1]])
        acc_up_cmss = -(vd - vd_prev) / np.maximum(dt, 1e-9) * 100.0
        energy = c.energy_wh + np.cumsum(tr.battery_v * tr.battery_a * dt) / 3600.0
        share = np.maximum(tr.rotor_rpm, 0.0) ** 3
        esc_a = tr.battery_a[:, None] * share / np.maximum(share.sum(axis=1, keepdims=True), 1e-9)
        assert c.esc_mah is not None
        esc_mah = c.esc_mah + np.cumsum(esc_a * dt[:, None], axis=0) / 3.6

        i = self._pick(t, r.att_hz, "ATT")
        ekf_e = tr.ekf_euler_rad[0]
        blocks.append(
            _Block(
                "ATT",
                self._us(t[i]) + _OFFSET_US["ATT"],
                {
                    "DesRoll": _deg(tr.des_euler_rad[i, 0]),
                    "Roll": _deg(ekf_e[i, 0]),
                    "DesPitch": _deg(tr.des_euler_rad[i, 1]),
                    "Pitch": _deg(ekf_e[i, 1]),
                    "DesYaw": _heading(tr.des_euler_rad[i, 2]),
                    "Yaw": _heading(ekf_e[i, 2]),
                    "AEKF": 3,
                },
            )
        )
        i = self._pick(t, r.rate_hz, "RATE")
        d, m, o = _deg(tr.des_rates_radps[i]), _deg(tr.rates_meas_radps[i]), tr.rate_out[i]
        blocks.append(
            _Block(
                "RATE",
                self._us(t[i]) + _OFFSET_US["RATE"],
                {
                    "RDes": d[:, 0],
                    "R": m[:, 0],
                    "ROut": o[:, 0],
                    "PDes": d[:, 1],
                    "P": m[:, 1],
                    "POut": o[:, 1],
                    "YDes": d[:, 2],
                    "Y": m[:, 2],
                    "YOut": o[:, 2],
                    "ADes": acc_up_cmss[i],
                    "A": acc_up_cmss[i],
                    "AOut": o[:, 3],
                    "AOutSlew": 0.0,
                },
            )
        )
        i = self._pick(t, r.xkf_hz, "XKF")
        for core in range(min(EKF_CORES, tr.ekf_pos_ned_m.shape[0])):
            blocks.extend(self._xkf(tr, core, i, t))
        i = self._pick(t, r.esc_hz, "ESC")
        for inst in range(self.frame.rotor_count):
            blocks.append(
                _Block(
                    "ESC",
                    self._us(t[i]) + _OFFSET_US["ESC"] + 20 * inst,
                    {
                        "Instance": inst,
                        "RPM": tr.esc_rpm[i, inst],
                        "RawRPM": tr.esc_rpm[i, inst],
                        "Volt": tr.battery_v[i],
                        "Curr": esc_a[i, inst],
                        "Temp": 30.0 + 0.4 * esc_a[i, inst],
                        "CTot": esc_mah[i, inst],
                        "MotTemp": 35.0 + 0.6 * esc_a[i, inst],
                        "Err": 0.0,
                    },
                )
            )
        i = self._pick(t, r.rcou_hz, "RCOU")
        rcou = {f"C{ch + 1}": np.rint(tr.pwm_us[i, ch]) for ch in range(self.frame.rotor_count)}
        blocks.append(_Block("RCOU", self._us(t[i]) + _OFFSET_US["RCOU"], rcou))
        blocks.append(self._bat(tr, self._pick(t, r.bat_hz, "BAT"), t, energy))
        i = self._pick(t, r.imu_hz, "IMU")
        blocks.append(
            _Block(
                "IMU",
                self._us(t[i]) + _OFFSET_US["IMU"],
                {
                    "I": 0,
                    "GyrX": tr.gyro_radps[i, 0],
                    "GyrY": tr.gyro_radps[i, 1],
                    "GyrZ": tr.gyro_radps[i, 2],
                    "AccX": tr.accel_body_mps2[i, 0],
                    "AccY": tr.accel_body_mps2[i, 1],
                    "AccZ": tr.accel_body_mps2[i, 2],
                    "T": 45.0,
                    "GH": 1,
                    "AH": 1,
                    "GHz": 1000,
                    "AHz": 1000,
                },
            )
        )
        i = self._pick(t, r.vibe_hz, "VIBE")
        blocks.append(_Block("VIBE", self._us(t[i]) + _OFFSET_US["VIBE"], {
            "IMU": 0, "VibeX": tr.vibe_mps2[i, 0], "VibeY": tr.vibe_mps2[i, 1],
            "VibeZ": tr.vibe_mps2[i, 2], "Clip": 0}))  # fmt: skip

        c.last_t_s, c.last_vd = float(t[-1]), float(vd[-1])
        c.energy_wh, c.esc_mah = float(energy[-1]), esc_mah[-1].copy()
        self._emit(blocks)

    def _xkf(self, tr: FlightTrace, core: int, i: npt.NDArray[np.intp], t: Array) -> list[_Block]:
        e, v = tr.ekf_euler_rad[core, i], tr.ekf_vel_ned_mps[core, i]
        p, g = tr.ekf_pos_ned_m[core, i], _deg(tr.ekf_gyro_bias_radps[core, i])
        us = self._us(t[i]) + _OFFSET_US["XKF1"] + 10 * core
        xkf1 = _Block("XKF1", us, {
            "C": core, "Roll": _deg(e[:, 0]), "Pitch": _deg(e[:, 1]),
            "Yaw": np.minimum(_heading(e[:, 2]), 359.99), "VN": v[:, 0], "VE": v[:, 1],
            "VD": v[:, 2], "dPD": v[:, 2], "PN": p[:, 0], "PE": p[:, 1], "PD": p[:, 2],
            "GX": g[:, 0], "GY": g[:, 1], "GZ": g[:, 2], "OH": 0.0})  # fmt: skip
        # innovation test ratios from the estimator's actual error (healthy: well below 1)
        vel_err = np.linalg.norm(v - tr.vel_ned_mps[i], axis=1)
        pos_err = np.linalg.norm(p[:, :2] - tr.pos_ned_m[i, :2], axis=1)
        hgt_err = np.abs(p[:, 2] - tr.pos_ned_m[i, 2])
        xkf4 = _Block("XKF4", us + _OFFSET_US["XKF4"] - _OFFSET_US["XKF1"], {
            "C": core, "SV": np.minimum(vel_err / 0.5, 3.0), "SP": np.minimum(pos_err / 1.0, 3.0),
            "SH": np.minimum(hgt_err / 1.0, 3.0), "SM": 0.05, "SVT": 0.0,
            "errRP": 0.006, "OFN": 0.0, "OFE": 0.0, "FS": 0, "TS": 0, "SS": 113471, "GPS": 0,
            "PI": 0})  # fmt: skip
        return [xkf1, xkf4]

    def _bat(self, tr: FlightTrace, i: npt.NDArray[np.intp], t: Array, energy: Array) -> _Block:
        res = float(tr.label.get("airframe", {}).get("battery_r_ohm", 0.0))
        cap = float(tr.params.get("BATT_CAPACITY", PARAM_DEFAULTS["BATT_CAPACITY"]))
        rem = np.clip(100.0 - tr.battery_mah[i] / max(cap, 1.0) * 100.0, 0.0, 100.0)
        return _Block("BAT", self._us(t[i]) + _OFFSET_US["BAT"], {
            "Inst": 0, "Volt": tr.battery_v[i], "VoltR": tr.battery_v[i] + tr.battery_a[i] * res,
            "Curr": tr.battery_a[i], "CurrTot": tr.battery_mah[i], "EnrgTot": energy[i],
            "Temp": 25.0, "Res": res, "RemPct": np.rint(rem), "H": 1, "SH": 100})  # fmt: skip

    def _armed_records(self, t: Array, armed: npt.NDArray[np.bool_]) -> None:
        prev = np.concatenate([[self._carry.armed], armed[:-1]])
        for k in np.flatnonzero(armed != prev):
            state = bool(armed[k])
            self._queue("ARM", [t[k]], ArmState=[int(state)], ArmChecks=[0xFFFF if state else 0],
                        Forced=[0], Method=[0 if state else 1])  # fmt: skip
            self.event(float(t[k]) + 50e-6, EV_ARMED if state else EV_DISARMED)  # after ARM
        if len(armed):
            self._carry.armed = bool(armed[-1])

    # -- output -----------------------------------------------------------------------------
    def _take(self) -> bytes:
        data = self._buf.getvalue()
        self._buf.seek(0)
        self._buf.truncate()
        return data

    def _emit(self, blocks: list[_Block]) -> None:
        """Encode blocks with the DataFlash writer, then put their records in time order."""
        starts, lens, times = [], [], []
        pos = 0
        for b in blocks:
            n = len(b.time_us)
            if n == 0:
                continue
            cols = {k: (np.broadcast_to(v, (n,)) if np.ndim(v) == 0 else v)
                    for k, v in b.columns.items()}  # fmt: skip
            self._w.write_many(b.name, {"TimeUS": b.time_us, **cols})
            size = self._len[b.name]
            starts.append(pos + size * np.arange(n, dtype=np.int64))
            lens.append(np.full(n, size, dtype=np.int64))
            times.append(b.time_us)
            pos += n * size
        if not starts:
            return
        data = np.frombuffer(self._take(), dtype=np.uint8)
        order = np.argsort(np.concatenate(times), kind="stable")
        s, ln = np.concatenate(starts)[order], np.concatenate(lens)[order]
        out_start = np.cumsum(ln) - ln
        idx = np.repeat(s - out_start, ln) + np.arange(int(ln.sum()), dtype=np.int64)
        self._fh.write(data[idx].tobytes())
        self.records += len(order)

    def flush(self) -> None:
        self._emit(self._pending)
        self._pending = []
        self._fh.flush()

    def close(self) -> None:
        if self._closed:
            return
        self.flush()
        self._w.close()
        self._fh.close()
        self._closed = True

    def __enter__(self) -> LogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def write_log(
    trace: FlightTrace,
    path: str | Path,
    rates: LogRates | None = None,
    messages: Iterable[tuple[float, str]] = (),
    named_values: Iterable[tuple[float, str, float]] = (),
) -> Path:
    """Write one flight as a DataFlash log; returns the path."""
    with LogWriter(path, trace.frame, trace.params, rates) as w:
        for t_s, text in messages:
            w.message(t_s, text)
        for t_s, name, value in named_values:
            w.named_value(t_s, name, value)
        w.write_trace(trace)
    return Path(path)


def trace_slice(tr: FlightTrace, start: int, stop: int) -> FlightTrace:
    """Samples ``start:stop`` of a trace (events and modes after the previous sample, up to the
    last one: the slices of a trace partition its events as ``LogWriter.write_trace`` takes them)."""
    t = tr.t_s[start:stop]
    lo = float(tr.t_s[start - 1]) if start > 0 else -math.inf
    hi = float(t[-1]) if len(t) else -math.inf
    kw: dict[str, Any] = {}
    for name in FlightTrace.__dataclass_fields__:
        v = getattr(tr, name)
        if name.startswith("ekf_"):
            kw[name] = v[:, start:stop]
        elif isinstance(v, np.ndarray):
            kw[name] = v[start:stop]
        elif name in ("events", "modes"):
            kw[name] = [(ts, x) for ts, x in v if lo < ts <= hi]
        else:
            kw[name] = v
    return FlightTrace(**kw)


def concat_traces(parts: list[FlightTrace]) -> FlightTrace:
    """Consecutive chunks of one flight as one trace (events, modes, params: the last chunk's)."""
    last = parts[-1]
    if len(parts) == 1:
        return last
    kw: dict[str, Any] = {}
    for name in FlightTrace.__dataclass_fields__:
        v = getattr(last, name)
        if name.startswith("ekf_"):
            kw[name] = np.concatenate([getattr(p, name) for p in parts], axis=1)
        elif isinstance(v, np.ndarray):
            kw[name] = np.concatenate([getattr(p, name) for p in parts], axis=0)
        else:
            kw[name] = v
    return FlightTrace(**kw)
