"""The one decode table: raw message type -> canonical stream, units converted once, here.

Each ``Entry`` names a raw type, the canonical stream it feeds, and its fields as
``(canonical field, raw field, scale)``; the same entries decode whole DataFlash columns at once
(``decode_log``, ``iter_samples``) and single pymavlink messages from a ``.tlog`` or a live link
(``decode_mavlink``). Streams and units are those of ``monitor.logs.logdata``; two auxiliary streams
ride along: ``battery`` (voltage_v, current_a; NaN where the vehicle does not report them) and
``vehicle`` (mav_type, live HEARTBEAT only).

==================  ==============  ==========================================================
raw type            stream          fields, scale (selection)
==================  ==============  ==========================================================
ATT                 attitude        roll, pitch, yaw = Roll, Pitch, Yaw * pi/180
RATE                rates           p, q, r = R, P, Y * pi/180
XKF1 (else NKF1)    ekf             pn pe pd vn ve vd = PN PE PD VN VE VD (primary core: XKF4.PI
                                    at the time of the record, else the lowest C; NKF1 has no C)
ESC                 esc{i+1}        rpm = RPM (Instance i)
RCOU                motors          c1..c14 = C1..C14 (microseconds)
EV, ARM             armed           armed = 1 on EV Id 10 / ArmState 1, 0 on EV Id 11 / 0
BAT                 battery         voltage_v, current_a = Volt, Curr (instance 0)
ATTITUDE            attitude/rates  roll pitch yaw; p q r = rollspeed pitchspeed yawspeed (rad)
LOCAL_POSITION_NED  ekf             pn pe pd vn ve vd = x y z vx vy vz
ESC_TELEMETRY_1_TO_4/5_TO_8  esc1..8  rpm = rpm[k]
SERVO_OUTPUT_RAW    motors          c1..c16 = servo1_raw..servo16_raw (port 0 only)
HEARTBEAT           armed, vehicle  armed = base_mode & 128; mav_type = type (autopilots only)
SYS_STATUS          battery         voltage_v = voltage_battery / 1000, current_a = current / 100
==================  ==============  ==========================================================

Time: DataFlash ``t_s = (TimeUS - first TimeUS of the log) / 1e6``; live, ``MavClock`` turns
time_boot_ms / time_usec into seconds from the first timed message seen (messages without a time
take the clock's latest time; a vehicle reboot continues log time instead of going back).

Bad samples never reach the streams: a sample with a non-finite value is dropped (not for the
auxiliary ``battery``), and so is a sample older than the latest sample of its stream (time going
backwards). Both are counted (``LogData.skipped``) and reported once in ``LogData.warnings``.
``iter_samples`` yields exactly the kept samples of ``decode_log``, in file (log) order.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.logs.dataflash import DataFlashLog
from monitor.logs.logdata import LogData, Sample, Stream

log = logging.getLogger(__name__)

DEG = math.pi / 180.0
EV_ARMED, EV_DISARMED = 10, 11
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_AUTOPILOT_INVALID = 8
AUXILIARY_STREAMS = frozenset({"battery", "vehicle"})  # may hold NaN: "not reported"

Array = npt.NDArray[Any]


@dataclass(frozen=True)
class Field:
    """Canonical field ``name`` = raw field ``src`` * ``scale``."""

    name: str
    src: str
    scale: float = 1.0


@dataclass(frozen=True)
class Entry:
    """One raw message type feeding one canonical stream."""

    raw: str
    stream: str
    fields: tuple[Field, ...]
    select: str = ""  # special handling: "core", "instance", "armed", "bat0", "esc_tel", ...
    partial: bool = False  # the raw type may hold only the first fields (RCOU C1..C14 of c1..c16)


def _fields(*triples: tuple[str, str, float]) -> tuple[Field, ...]:
    return tuple(Field(n, s, k) for n, s, k in triples)


_EKF_DF = _fields(*[(n, n.upper(), 1.0) for n in ("pn", "pe", "pd", "vn", "ve", "vd")])
DATAFLASH_TABLE: dict[str, tuple[Entry, ...]] = {
    "ATT": (
        Entry(
            "ATT",
            "attitude",
            _fields(("roll", "Roll", DEG), ("pitch", "Pitch", DEG), ("yaw", "Yaw", DEG)),
        ),
    ),
    "RATE": (Entry("RATE", "rates", _fields(("p", "R", DEG), ("q", "P", DEG), ("r", "Y", DEG))),),
    "XKF1": (Entry("XKF1", "ekf", _EKF_DF, "core"),),
    "NKF1": (Entry("NKF1", "ekf", _EKF_DF, "core"),),
    "ESC": (Entry("ESC", "esc{}", _fields(("rpm", "RPM", 1.0)), "instance"),),
    "RCOU": (
        Entry(
            "RCOU", "motors", _fields(*[(f"c{k}", f"C{k}", 1.0) for k in range(1, 17)]), "", True
        ),
    ),
    "EV": (Entry("EV", "armed", _fields(("armed", "Id", 1.0)), "ev"),),
    "ARM": (Entry("ARM", "armed", _fields(("armed", "ArmState", 1.0))),),
    "BAT": (
        Entry(
            "BAT",
            "battery",
            _fields(("voltage_v", "Volt", 1.0), ("current_a", "Curr", 1.0)),
            "bat0",
        ),
    ),
}
_EKF_MAV = _fields(
    ("pn", "x", 1.0),
    ("pe", "y", 1.0),
    ("pd", "z", 1.0),
    ("vn", "vx", 1.0),
    ("ve", "vy", 1.0),
    ("vd", "vz", 1.0),
)
MAVLINK_TABLE: dict[str, tuple[Entry, ...]] = {
    "ATTITUDE": (
        Entry(
            "ATTITUDE",
            "attitude",
            _fields(("roll", "roll", 1.0), ("pitch", "pitch", 1.0), ("yaw", "yaw", 1.0)),
        ),
        Entry(
            "ATTITUDE",
            "rates",
            _fields(("p", "rollspeed", 1.0), ("q", "pitchspeed", 1.0), ("r", "yawspeed", 1.0)),
        ),
    ),
    "LOCAL_POSITION_NED": (Entry("LOCAL_POSITION_NED", "ekf", _EKF_MAV),),
    "ESC_TELEMETRY_1_TO_4": (
        Entry("ESC_TELEMETRY_1_TO_4", "esc{}", _fields(("rpm", "rpm", 1.0)), "esc_tel"),
    ),
    "ESC_TELEMETRY_5_TO_8": (
        Entry("ESC_TELEMETRY_5_TO_8", "esc{}", _fields(("rpm", "rpm", 1.0)), "esc_tel"),
    ),
    "SERVO_OUTPUT_RAW": (
        Entry(
            "SERVO_OUTPUT_RAW",
            "motors",
            _fields(*[(f"c{k}", f"servo{k}_raw", 1.0) for k in range(1, 17)]),
            "port0",
        ),
    ),
    "HEARTBEAT": (
        Entry("HEARTBEAT", "armed", _fields(("armed", "base_mode", 1.0)), "hb_armed"),
        Entry("HEARTBEAT", "vehicle", _fields(("mav_type", "type", 1.0)), "hb"),
    ),
    "SYS_STATUS": (
        Entry(
            "SYS_STATUS",
            "battery",
            _fields(("voltage_v", "voltage_battery", 1e-3), ("current_a", "current_battery", 1e-2)),
            "sys",
        ),
    ),
}
_SELECT_COLUMNS = {"instance": ("Instance",), "ev": ("Id",)}  # read besides the fields


# -- batch (DataFlash) -------------------------------------------------------------------------
@dataclass
class _Block:
    stream: str
    t_s: npt.NDArray[np.float64]
    offsets: npt.NDArray[np.int64]
    values: dict[str, npt.NDArray[np.float64]]


@dataclass
class _Decoded:
    blocks: dict[str, _Block]
    warnings: list[str] = field(default_factory=list)
    dropped: int = 0
    nonfinite: dict[str, _Block] = field(default_factory=dict)  # the dropped NaN samples


def _scaled(
    cols: dict[str, Array], fields: tuple[Field, ...]
) -> dict[str, npt.NDArray[np.float64]]:
    return {f.name: cols[f.src].astype(np.float64) * f.scale for f in fields if f.src in cols}


def _primary_core(df: DataFlashLog, name: str) -> npt.NDArray[np.bool_]:
    """Records of ``name`` (XKF1/NKF1) from the primary core at their time."""
    cols, offs = df.columns(name), df.offsets(name)
    if "C" not in cols:
        return np.ones(len(offs), dtype=bool)
    core = cols["C"].astype(np.int64)
    lowest = int(core.min())
    primary = np.full(len(core), lowest, dtype=np.int64)
    status = name[:3] + "4"  # XKF4 / NKF4 carry PI, the primary core index
    if status in df and "PI" in df.columns(status):
        j = np.searchsorted(df.offsets(status), offs) - 1
        seen = j >= 0
        primary[seen] = df.columns(status)["PI"].astype(np.int64)[j[seen]]
        primary[~np.isin(primary, np.unique(core))] = lowest
    keep: npt.NDArray[np.bool_] = core == primary
    return keep


def _df_entry(df: DataFlashLog, e: Entry, out: _Decoded) -> list[_Block]:
    cols = df.columns(e.raw)
    t, offs = df.time_s(e.raw), df.offsets(e.raw)
    vals = _scaled(cols, e.fields)
    if e.select == "core":
        keep = _primary_core(df, e.raw)
        return [_Block(e.stream, t[keep], offs[keep], {k: v[keep] for k, v in vals.items()})]
    if e.select == "ev":
        ids = cols["Id"]
        keep = (ids == EV_ARMED) | (ids == EV_DISARMED)
        armed = (ids[keep] == EV_ARMED).astype(np.float64)
        return [_Block(e.stream, t[keep], offs[keep], {"armed": armed})]
    if e.select == "bat0":
        inst_col = next((c for c in ("Instance", "Inst") if c in cols), None)
        keep = cols[inst_col] == 0 if inst_col else np.ones(len(t), dtype=bool)
        return [_Block(e.stream, t[keep], offs[keep], {k: v[keep] for k, v in vals.items()})]
    if e.select == "instance":
        inst = cols["Instance"].astype(np.int64)
        present = sorted(set(np.unique(inst).tolist()))
        missing = sorted(set(range(max(present) + 1)) - set(present)) if present else []
        if missing:
            out.warnings.append(
                f"{e.raw}: no instance {missing} (motor {[m + 1 for m in missing]}); "
                f"instances present {present}"
            )
        blocks = []
        for i in present:
            keep = inst == i
            vk = {k: v[keep] for k, v in vals.items()}
            blocks.append(_Block(e.stream.format(i + 1), t[keep], offs[keep], vk))
        return blocks
    return [_Block(e.stream, t, offs, vals)]


def _clean(b: _Block, out: _Decoded) -> _Block:
    """Drop non-finite samples (canonical streams) and samples going back in time."""
    n = len(b.t_s)
    ok = np.isfinite(b.t_s)
    if b.stream not in AUXILIARY_STREAMS:
        for v in b.values.values():
            ok &= np.isfinite(v)
    if n - int(ok.sum()):
        out.warnings.append(f"{b.stream}: dropped {n - int(ok.sum())} samples with NaN fields")
        nf = np.flatnonzero(~ok & np.isfinite(b.t_s))
        vals = {k: v[nf] for k, v in b.values.items()}
        out.nonfinite[b.stream] = _Block(b.stream, b.t_s[nf], b.offsets[nf], vals)
    t = b.t_s[ok]
    mono = t >= np.maximum.accumulate(t) if len(t) else np.ones(0, dtype=bool)
    back = len(t) - int(mono.sum())
    if back:
        out.warnings.append(f"{b.stream}: dropped {back} samples going back in time")
    keep = np.flatnonzero(ok)[mono]
    out.dropped += n - len(keep)
    return _Block(b.stream, b.t_s[keep], b.offsets[keep], {k: v[keep] for k, v in b.values.items()})


def _decode_df(df: DataFlashLog) -> _Decoded:
    out = _Decoded({})
    raw: dict[str, list[_Block]] = {}
    for name, entries in DATAFLASH_TABLE.items():
        if name not in df or df.time_us(name) is None or len(df.offsets(name)) == 0:
            continue
        if name == "NKF1" and "XKF1" in df:
            continue  # 4.x logs define NKF1 too; XKF1 is their EKF3
        cols = df.columns(name)
        present = {c for c, v in cols.items() if v.dtype.kind in "biuf" and v.ndim == 1}
        for e in entries:
            need = [f.src for f in (e.fields[:1] if e.partial else e.fields)]
            missing = [c for c in (*need, *_SELECT_COLUMNS.get(e.select, ())) if c not in present]
            if missing:
                out.warnings.append(f"{name} has no numeric {', '.join(missing)}: not decoded")
                continue
            for b in _df_entry(df, e, out):
                raw.setdefault(b.stream, []).append(b)
    for stream, blocks in raw.items():
        if len(blocks) == 1:
            merged = blocks[0]
        else:  # several raw types feed one stream (EV and ARM): interleave in log order
            offs = np.concatenate([b.offsets for b in blocks])
            order = np.argsort(offs, kind="stable")
            names = blocks[0].values.keys()
            vals = {k: np.concatenate([b.values[k] for b in blocks])[order] for k in names}
            merged = _Block(
                stream, np.concatenate([b.t_s for b in blocks])[order], offs[order], vals
            )
        cleaned = _clean(merged, out)
        if len(cleaned.t_s):
            out.blocks[stream] = cleaned
    if "ekf" not in out.blocks:
        out.warnings.append("no EKF messages (XKF1/NKF1): no reference timeline")
    return out


def decode_log(df: DataFlashLog) -> LogData:
    """A whole DataFlash log -> canonical streams (vectorised over each type's columns)."""
    dec = _decode_df(df)
    streams = {name: Stream(name, b.t_s, b.values) for name, b in sorted(dec.blocks.items())}
    rates: dict[str, float] = {}
    for name, n in df.counts.items():
        t_us = df.time_span_us(name)  # None without TimeUS or with fewer than two records
        if n >= 2 and t_us is not None:
            span = (float(t_us[1]) - float(t_us[0])) / 1e6
            if span > 0:
                rates[name] = (n - 1) / span
    for w in dec.warnings:
        log.warning("%s: %s", df.name, w)
    return LogData(
        streams=streams,
        params=dict(df.params),
        param_records=df.param_records,
        messages=list(df.messages),
        firmware=df.firmware,
        message_counts=dict(df.counts),
        message_rates_hz=rates,
        warnings=[*df.warnings, *dec.warnings],
        skipped=df.skipped + dec.dropped,
        truncated=df.truncated,
    )


def iter_samples(df: DataFlashLog, nonfinite: bool = False) -> Iterator[Sample]:
    """The samples of ``decode_log(df)``, one by one in file (log) order: the streaming path.
    ``nonfinite``: with the samples dropped for NaN fields too, in their place (the input checks
    of ``monitor.pipeline.plausibility`` see them; the pipeline drops them)."""
    dec = _decode_df(df)
    blocks = list(dec.blocks.values()) + (list(dec.nonfinite.values()) if nonfinite else [])
    if not blocks:
        return
    offs = np.concatenate([b.offsets for b in blocks])
    which = np.concatenate(
        [np.full(len(b.offsets), i, dtype=np.int64) for i, b in enumerate(blocks)]
    )
    index = np.concatenate([np.arange(len(b.offsets), dtype=np.int64) for b in blocks])
    order = np.argsort(offs, kind="stable")
    cols = [
        (b.stream, b.t_s.tolist(), [(k, v.tolist()) for k, v in b.values.items()]) for b in blocks
    ]
    for w, i in zip(which[order].tolist(), index[order].tolist(), strict=True):
        stream, t, vals = cols[w]
        yield Sample(stream, t[i], {k: v[i] for k, v in vals})


# -- live / tlog (pymavlink messages) ----------------------------------------------------------
class MavClock:
    """Turns a vehicle's boot times into log time (seconds from the first timed message seen).

    A boot time more than ``reboot_s`` older than the latest one is a vehicle reboot: log time goes
    on from where it was. ``time_usec`` fields that are 32-bit microseconds (SERVO_OUTPUT_RAW) are
    unwrapped against the latest boot time. ``accept`` drops per stream samples going back in
    time and, unless asked to keep them, the non-finite ones; ``dropped`` counts what it drops,
    ``nonfinite`` the non-finite samples it kept."""

    WRAP_US_S = 2**32 * 1e-6

    def __init__(self, reboot_s: float = 5.0) -> None:
        self.reboot_s = reboot_s
        self._base: float | None = None  # boot seconds at log time ``_offset``
        self._offset = 0.0
        self._last_boot = 0.0
        self._now = 0.0
        self._last: dict[str, float] = {}
        self.reboots = 0
        self.dropped = 0
        self.nonfinite = 0

    def now(self) -> float:
        """Latest log time (0.0 before the first timed message)."""
        return self._now

    def from_boot_s(self, boot_s: float) -> float:
        if self._base is None:
            self._base = self._last_boot = boot_s
        elif boot_s < self._last_boot - self.reboot_s:
            self.reboots += 1
            log.warning("vehicle boot time went back %.1f s: reboot", self._last_boot - boot_s)
            self._offset, self._base, self._last_boot = self._now, boot_s, boot_s
        else:
            self._last_boot = max(self._last_boot, boot_s)
        t = boot_s - self._base + self._offset
        self._now = max(self._now, t)
        return t

    def from_boot_ms(self, ms: float) -> float:
        return self.from_boot_s(ms * 1e-3)

    def from_usec32(self, us: float) -> float:
        """A 32-bit microsecond boot time, unwrapped to the wrap nearest the latest boot time."""
        s = us * 1e-6
        if self._base is not None:
            s += round((self._last_boot - s) / self.WRAP_US_S) * self.WRAP_US_S
        return self.from_boot_s(s)

    def accept(self, sample: Sample, nonfinite: bool = False) -> bool:
        """False (and counted) for a sample older than its stream's last one, and for one with
        NaN fields unless ``nonfinite`` (then kept for the input checks to name, and counted)."""
        bad = sample.stream not in AUXILIARY_STREAMS and not all(
            math.isfinite(v) for v in sample.values.values()
        )
        if (bad and not nonfinite) or sample.t_s < self._last.get(sample.stream, -math.inf):
            self.dropped += 1
            return False
        self.nonfinite += bad
        self._last[sample.stream] = sample.t_s
        return True


def _mav_time(msg: Any, clock: MavClock) -> float:
    if hasattr(msg, "time_boot_ms"):
        return clock.from_boot_ms(float(msg.time_boot_ms))
    if hasattr(msg, "time_usec"):
        return clock.from_usec32(float(msg.time_usec) % 2**32)
    return clock.now()


def _values(msg: Any, fields: tuple[Field, ...]) -> dict[str, float]:
    return {f.name: float(getattr(msg, f.src)) * f.scale for f in fields if hasattr(msg, f.src)}


def _mav_esc(msg: Any, e: Entry, t: float) -> list[Sample]:
    first = 5 if e.raw.endswith("5_TO_8") else 1
    return [Sample(e.stream.format(first + k), t, {"rpm": float(r)}) for k, r in enumerate(msg.rpm)]


def _mav_sys(msg: Any, e: Entry, t: float) -> list[Sample]:
    v = float(msg.voltage_battery)
    c = float(msg.current_battery)
    return [
        Sample(
            e.stream,
            t,
            {
                "voltage_v": math.nan if v >= 65535 else v * 1e-3,
                "current_a": math.nan if c < 0 else c * 1e-2,
            },
        )
    ]


_MAV_SPECIAL: dict[str, Callable[[Any, Entry, float], list[Sample]]] = {
    "esc_tel": _mav_esc,
    "sys": _mav_sys,
    "hb_armed": lambda m, e, t: [
        Sample(e.stream, t, {"armed": float(bool(int(m.base_mode) & MAV_MODE_FLAG_SAFETY_ARMED))})
    ],
    "hb": lambda m, e, t: [Sample(e.stream, t, {"mav_type": float(m.type)})],
    "port0": lambda m, e, t: [Sample(e.stream, t, _values(m, e.fields))] if m.port == 0 else [],
}


def decode_mavlink(msg: Any, clock: MavClock, nonfinite: bool = False) -> list[Sample]:
    """One pymavlink message -> its canonical samples ([] for types outside the table).
    ``nonfinite``: samples with NaN or infinite fields too (the live daemon's input checks name
    them, as ``iter_samples(..., nonfinite=True)`` does for a replayed log)."""
    entries = MAVLINK_TABLE.get(msg.get_type())
    if entries is None:
        return []
    if msg.get_type() == "HEARTBEAT" and int(msg.autopilot) == MAV_AUTOPILOT_INVALID:
        return []  # a ground station or companion computer, not the vehicle
    t = _mav_time(msg, clock)
    out: list[Sample] = []
    for e in entries:
        special = _MAV_SPECIAL.get(e.select)
        samples = special(msg, e, t) if special else [Sample(e.stream, t, _values(msg, e.fields))]
        out.extend(s for s in samples if clock.accept(s, nonfinite))
    return out


def samples_to_streams(samples: list[Sample]) -> dict[str, Stream]:
    """Group samples (in arrival order) into canonical streams."""
    grouped: dict[str, list[Sample]] = {}
    for s in samples:
        grouped.setdefault(s.stream, []).append(s)
    streams = {}
    for name, group in sorted(grouped.items()):
        keys = list(group[0].values)
        t = np.array([s.t_s for s in group], dtype=np.float64)
        vals = {
            k: np.array([s.values.get(k, math.nan) for s in group], dtype=np.float64) for k in keys
        }
        streams[name] = Stream(name, t, vals)
    return streams
