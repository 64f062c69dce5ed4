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
from sitl.dflayouts import LAYOUTS, PARAM_DEFAULTS, all_param_defaults, frame_message, log_params
from sitl.logshape import LogShape
from sitl.trace import FlightTrace

FIRMWARE = "ArduCopter V4.5.7 (fdi-sitl simulated)"
START_US = 20_000_000  # the log starts 20 s after boot, as a log that starts at power-up does
EKF_CORES = 2
Array = npt.NDArray[np.float64]


# Microsecond offsets within a logging tick: the firmware writes these one after another.
_OFFSET_US = dict(
    ATT=0, RATE=40, XKF1=900, XKF4=960, ESC=1500, RCOU=1800, BAT=2100, IMU=300, VIBE=2400
)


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
        realism: Mapping[str, Any] | None = None,
    ) -> None:
        self.path = Path(path)
        self.frame = frame_by_name(frame)
        # the log-format effect (sitl.effects): a label's "realism" entry with log_format on
        on = realism is not None and realism.get("effects", {}).get("log_format", False)
        self.start_us = int(start_us)
        self.realism = LogShape(realism, self.start_us) if on and realism else None
        self._chunk_picks: dict[float, tuple[npt.NDArray[np.intp], Array]] = {}
        self.rates = rates or LogRates()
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
        self._header(params, firmware)

    def _header(self, params: Mapping[str, float] | None, firmware: str) -> None:
        full = self.realism is not None  # a 4.x vehicle's whole parameter set
        p = log_params(self.frame, params, full_set=full)
        defaults = all_param_defaults() if full else PARAM_DEFAULTS
        self._queue(
            "PARM",
            [0.0] * len(p),
            Name=list(p),
            Value=list(p.values()),
            Default=[defaults.get(k, v) for k, v in p.items()],
        )
        boot = [
            firmware,
            "fdi-sitl: simulated vehicle (no flight hardware)",
            f"RCOut: PWM:1-{self.frame.rotor_count}",
            frame_message(self.frame),
        ]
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
        """Indices where floor(t * hz) advances (carried across chunks, per stream); with the log
        format effect, the instants of the vehicle's scheduler (``LogShape.pick``), shared by
        the streams of one rate."""
        if self.realism is not None:
            if hz not in self._chunk_picks:
                self._chunk_picks[hz] = self.realism.pick(t_s, hz)
            return self._chunk_picks[hz][0]
        k = np.floor(t_s * hz + 1e-6).astype(np.int64)
        prev = np.concatenate([[self._carry.last_tick.get(stream, -(2**62))], k[:-1]])
        if len(k):
            self._carry.last_tick[stream] = int(k[-1])
        return np.flatnonzero(k > prev)

    def write_trace(self, tr: FlightTrace) -> None:
        """Append a trace (or the next chunk of one): all its streams, in time order."""
        if self._closed:
            raise ValueError(f"{self.path}: log already closed")
        if len(tr.t_s) == 0:
            return
        t = np.asarray(tr.t_s, dtype=np.float64)
        c = self._carry
        dt = np.diff(np.concatenate([[t[0] if c.last_t_s is None else c.last_t_s], t]))
        if c.last_t_s is None:
            dt[0] = 1.0 / tr.rate_hz
        self._armed_records(t, np.asarray(tr.armed, dtype=bool))
        self._events_and_modes(tr, t)
        blocks = self._pending
        self._pending = []
        d = self._derived(tr, dt)
        self._chunk_picks = {}
        streams = [
            self._att(tr, t),
            self._rate(tr, t, d["acc_up_cmss"]),
            *self._xkf_all(tr, t),
            *self._esc(tr, t, d["esc_a"], d["esc_mah"]),
            self._rcou(tr, t),
            self._bat(tr, self._pick(t, self.rates.bat_hz, "BAT"), t, d["energy"]),
            *self._imu(tr, t),
            *self._vibe(tr, t),
        ]
        if self.realism is not None:
            streams = [self.realism.shape(b) for b in streams]
        blocks.extend(streams)
        c.last_t_s, c.last_vd = float(t[-1]), float(tr.ekf_vel_ned_mps[0, -1, 2])
        c.energy_wh, c.esc_mah = float(d["energy"][-1]), d["esc_mah"][-1].copy()
        self._emit(blocks)

    def _events_and_modes(self, tr: FlightTrace, t: Array) -> None:
        """Events and modes up to this chunk's end, each once; one learnt late (a live source may
        add it after its time) is logged at the end of what was already written."""
        c = self._carry
        done = -math.inf if c.last_t_s is None else c.last_t_s
        for ts, ev in tr.events:
            if ts <= t[-1] and (ts, ev) not in c.events and ev not in (EV_ARMED, EV_DISARMED):
                c.events.add((ts, ev))
                self.event(max(ts, done), ev)
        for ts, mode in tr.modes:
            if ts <= t[-1] and (ts, mode) not in c.modes:
                c.modes.add((ts, mode))
                self.mode(max(ts, done), mode)

    def _derived(self, tr: FlightTrace, dt: Array) -> dict[str, Array]:
        """Vertical acceleration (up, cm/s/s) from the EKF velocity, energy, and the ESCs' share of
        the current and charge, carried across chunks."""
        c = self._carry
        vd = tr.ekf_vel_ned_mps[0, :, 2]
        vd_prev = np.concatenate([[vd[0] if c.last_vd is None else c.last_vd], vd[:-1]])
        share = np.maximum(tr.rotor_rpm, 0.0) ** 3
        esc_a = tr.battery_a[:, None] * share / np.maximum(share.sum(axis=1, keepdims=True), 1e-9)
        assert c.esc_mah is not None
        return {
            "acc_up_cmss": -(vd - vd_prev) / np.maximum(dt, 1e-9) * 100.0,
            "energy": c.energy_wh + np.cumsum(tr.battery_v * tr.battery_a * dt) / 3600.0,
            "esc_a": esc_a,
            "esc_mah": c.esc_mah + np.cumsum(esc_a * dt[:, None], axis=0) / 3.6,
        }

    def _stamp(
        self, t: Array, i: npt.NDArray[np.intp], name: str, hz: float
    ) -> npt.NDArray[np.int64]:
        """TimeUS of a stream's records: the trace time, or the scheduler's instant."""
        when = self._chunk_picks[hz][1] if self.realism is not None else t[i]
        return self._us(when) + _OFFSET_US[name]

    def _att(self, tr: FlightTrace, t: Array) -> _Block:
        i = self._pick(t, self.rates.att_hz, "ATT")
        des, e = tr.des_euler_rad[i], tr.ekf_euler_rad[0, i]
        cols = {
            "DesRoll": _deg(des[:, 0]),
            "Roll": _deg(e[:, 0]),
            "DesPitch": _deg(des[:, 1]),
            "Pitch": _deg(e[:, 1]),
            "DesYaw": _heading(des[:, 2]),
            "Yaw": _heading(e[:, 2]),
            "AEKF": 3,
        }
        return _Block("ATT", self._stamp(t, i, "ATT", self.rates.att_hz), cols)

    def _rate(self, tr: FlightTrace, t: Array, acc_up_cmss: Array) -> _Block:
        i = self._pick(t, self.rates.rate_hz, "RATE")
        d, m, o = _deg(tr.des_rates_radps[i]), _deg(tr.rates_meas_radps[i]), tr.rate_out[i]
        cols: dict[str, Any] = {}
        for n, ax in enumerate("RPY"):
            cols.update({f"{ax}Des": d[:, n], ax: m[:, n], f"{ax}Out": o[:, n]})
        cols.update({"ADes": acc_up_cmss[i], "A": acc_up_cmss[i], "AOut": o[:, 3], "AOutSlew": 0.0})
        return _Block("RATE", self._stamp(t, i, "RATE", self.rates.rate_hz), cols)

    def _xkf_all(self, tr: FlightTrace, t: Array) -> list[_Block]:
        i = self._pick(t, self.rates.xkf_hz, "XKF")
        out: list[_Block] = []
        for core in range(min(EKF_CORES, tr.ekf_pos_ned_m.shape[0])):
            out.extend(self._xkf(tr, core, i, t))
        return out

    def _esc(self, tr: FlightTrace, t: Array, esc_a: Array, esc_mah: Array) -> list[_Block]:
        i = self._pick(t, self.rates.esc_hz, "ESC")
        out = []
        for inst in range(self.frame.rotor_count):
            a = esc_a[i, inst]
            cols = {
                "Instance": inst,
                "RPM": tr.esc_rpm[i, inst],
                "RawRPM": tr.esc_rpm[i, inst],
                "Volt": tr.battery_v[i],
                "Curr": a,
                "Temp": 30.0 + 0.4 * a,
                "CTot": esc_mah[i, inst],
                "MotTemp": 35.0 + 0.6 * a,
                "Err": 0.0,
            }
            out.append(_Block("ESC", self._stamp(t, i, "ESC", self.rates.esc_hz) + 20 * inst, cols))
        return out

    def _rcou(self, tr: FlightTrace, t: Array) -> _Block:
        i = self._pick(t, self.rates.rcou_hz, "RCOU")
        rcou = {f"C{ch + 1}": np.rint(tr.pwm_us[i, ch]) for ch in range(self.frame.rotor_count)}
        return _Block("RCOU", self._stamp(t, i, "RCOU", self.rates.rcou_hz), rcou)

    def _imu(self, tr: FlightTrace, t: Array) -> list[_Block]:
        i = self._pick(t, self.rates.imu_hz, "IMU")
        g, a = tr.gyro_radps[i], tr.accel_body_mps2[i]
        cols = {"I": 0, "GyrX": g[:, 0], "GyrY": g[:, 1], "GyrZ": g[:, 2]}
        cols.update({"AccX": a[:, 0], "AccY": a[:, 1], "AccZ": a[:, 2]})
        cols.update({"T": 45.0, "GH": 1, "AH": 1, "GHz": 1000, "AHz": 1000})
        block = _Block("IMU", self._stamp(t, i, "IMU", self.rates.imu_hz), cols)
        if self.realism is None:
            return [block]
        return self.realism.imu_instances(block)

    def _vibe(self, tr: FlightTrace, t: Array) -> list[_Block]:
        i = self._pick(t, self.rates.vibe_hz, "VIBE")
        v = tr.vibe_mps2[i]
        cols = {"IMU": 0, "VibeX": v[:, 0], "VibeY": v[:, 1], "VibeZ": v[:, 2], "Clip": 0}
        block = _Block("VIBE", self._stamp(t, i, "VIBE", self.rates.vibe_hz), cols)
        if self.realism is None:
            return [block]
        return self.realism.vibe_instances(block)

    def _xkf(self, tr: FlightTrace, core: int, i: npt.NDArray[np.intp], t: Array) -> list[_Block]:
        e, v = tr.ekf_euler_rad[core, i], tr.ekf_vel_ned_mps[core, i]
        p, g = tr.ekf_pos_ned_m[core, i], _deg(tr.ekf_gyro_bias_radps[core, i])
        us = self._stamp(t, i, "XKF1", self.rates.xkf_hz) + 10 * core
        xkf1 = _Block(
            "XKF1",
            us,
            {
                "C": core,
                "Roll": _deg(e[:, 0]),
                "Pitch": _deg(e[:, 1]),
                "Yaw": np.minimum(_heading(e[:, 2]), 359.99),
                "VN": v[:, 0],
                "VE": v[:, 1],
                "VD": v[:, 2],
                "dPD": v[:, 2],
                "PN": p[:, 0],
                "PE": p[:, 1],
                "PD": p[:, 2],
                "GX": g[:, 0],
                "GY": g[:, 1],
                "GZ": g[:, 2],
                "OH": 0.0,
            },
        )
        # innovation test ratios from the estimator's actual error (healthy: well below 1)
        vel_err = np.linalg.norm(v - tr.vel_ned_mps[i], axis=1)
        pos_err = np.linalg.norm(p[:, :2] - tr.pos_ned_m[i, :2], axis=1)
        hgt_err = np.abs(p[:, 2] - tr.pos_ned_m[i, 2])
        xkf4 = _Block(
            "XKF4",
            us + _OFFSET_US["XKF4"] - _OFFSET_US["XKF1"],
            {
                "C": core,
                "SV": np.minimum(vel_err / 0.5, 3.0),
                "SP": np.minimum(pos_err / 1.0, 3.0),
                "SH": np.minimum(hgt_err / 1.0, 3.0),
                "SM": 0.05,
                "SVT": 0.0,
                "errRP": 0.006,
                "OFN": 0.0,
                "OFE": 0.0,
                "FS": 0,
                "TS": 0,
                "SS": 113471,
                "GPS": 0,
                "PI": 0,
            },
        )
        return [xkf1, xkf4]

    def _bat(self, tr: FlightTrace, i: npt.NDArray[np.intp], t: Array, energy: Array) -> _Block:
        res = float(tr.label.get("airframe", {}).get("battery_r_ohm", 0.0))
        cap = float(tr.params.get("BATT_CAPACITY", PARAM_DEFAULTS["BATT_CAPACITY"]))
        rem = np.clip(100.0 - tr.battery_mah[i] / max(cap, 1.0) * 100.0, 0.0, 100.0)
        return _Block(
            "BAT",
            self._stamp(t, i, "BAT", self.rates.bat_hz),
            {
                "Inst": 0,
                "Volt": tr.battery_v[i],
                "VoltR": tr.battery_v[i] + tr.battery_a[i] * res,
                "Curr": tr.battery_a[i],
                "CurrTot": tr.battery_mah[i],
                "EnrgTot": energy[i],
                "Temp": 25.0,
                "Res": res,
                "RemPct": np.rint(rem),
                "H": 1,
                "SH": 100,
            },
        )

    def _armed_records(self, t: Array, armed: npt.NDArray[np.bool_]) -> None:
        prev = np.concatenate([[self._carry.armed], armed[:-1]])
        for k in np.flatnonzero(armed != prev):
            state = bool(armed[k])
            self._queue(
                "ARM",
                [t[k]],
                ArmState=[int(state)],
                ArmChecks=[0xFFFF if state else 0],
                Forced=[0],
                Method=[0 if state else 1],
            )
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
            cols = {
                k: (np.broadcast_to(v, (n,)) if np.ndim(v) == 0 else v)
                for k, v in b.columns.items()
            }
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
    realism = trace.label.get("realism")
    with LogWriter(path, trace.frame, trace.params, rates, realism=realism) as w:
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
