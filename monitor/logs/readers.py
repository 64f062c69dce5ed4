"""Log files -> canonical data: ``load_log(path) -> LogData`` and ``iter_log_samples(path)``.

The kind is found by content: a DataFlash ``.bin`` holds FMT records (``0xA3 0x95 0x80``) near its
start; a ``.tlog`` is MAVLink packets, each behind an 8-byte timestamp. Both go through the one
decode table in ``monitor.logs.decode`` (DataFlash columns at once; tlog messages one by one through
``decode_mavlink``), so a ``.bin`` and a ``.tlog`` of one flight give the same streams.

Bad input raises ``LogFormatError`` with a one-line message (missing or empty file, random bytes,
a non-DataFlash file named ``.bin``, a tlog without one MAVLink message) or is counted and logged
(``LogData.skipped``, ``LogData.warnings``: corrupt bytes, a truncated final record, NaN fields,
time going backwards, no EKF messages, a missing ESC instance). Every loop is bounded by the file
size, so no input makes a reader hang.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from monitor.errors import LogFormatError
from monitor.logs.dataflash import FMT_TYPE, HEAD, DataFlashLog
from monitor.logs.decode import (
    MavClock,
    decode_log,
    decode_mavlink,
    iter_samples,
    samples_to_streams,
)
from monitor.logs.logdata import LogData, Sample

log = logging.getLogger(__name__)

SNIFF_BYTES = 1 << 16
MAVLINK_STX = (0xFE, 0xFD)  # MAVLink 1 and 2 start bytes


def log_kind(path: str | Path) -> str:
    """``"bin"`` or ``"tlog"`` by content; LogFormatError when the file is neither."""
    p = Path(path)
    try:
        with p.open("rb") as fh:
            head = fh.read(SNIFF_BYTES)
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read ({exc.strerror})") from exc
    return _kind(p, head)


def _kind(p: Path, head: bytes) -> str:
    """``log_kind`` of a file whose first ``SNIFF_BYTES`` (or fewer) bytes are ``head``."""
    if not head:
        raise LogFormatError(f"{p}: empty file")
    if HEAD + bytes([FMT_TYPE]) in head:
        return "bin"
    if _looks_like_tlog(head):
        return "tlog"
    if p.suffix.lower() == ".bin":
        raise LogFormatError(f"{p}: not a DataFlash log (no FMT record in its first 64 KiB)")
    raise LogFormatError(f"{p}: neither a DataFlash log nor a MAVLink telemetry log")


def _looks_like_tlog(head: bytes) -> bool:
    """At least three packets that each start 8 bytes after the previous one ends."""
    ofs, seen = 0, 0
    while ofs + 10 < len(head) and seen < 3:
        stx = head[ofs + 8]
        if stx not in MAVLINK_STX:
            return False
        length = head[ofs + 9]
        ofs += 8 + (8 + length if stx == 0xFE else 12 + length + (13 if head[ofs + 10] & 1 else 0))
        seen += 1
    return seen >= 3 or (seen >= 1 and ofs == len(head))


def load_log(path: str | Path) -> LogData:
    """A ``.bin`` or ``.tlog`` file decoded into canonical streams."""
    p = Path(path)
    try:  # one read of a .bin: the sniffed head and the rest
        with p.open("rb") as fh:
            head = fh.read(SNIFF_BYTES)
            kind = _kind(p, head)
            if kind == "bin":
                fh.seek(0)
                buf = fh.read()
    except OSError as exc:
        raise LogFormatError(f"{p}: cannot read ({exc.strerror})") from exc
    if kind == "bin":
        return decode_log(DataFlashLog(buf, name=str(path)))
    return _load_tlog(p)


def iter_log_samples(path: str | Path) -> Iterator[Sample]:
    """The samples of ``load_log(path)`` one by one in log order (the streaming path)."""
    if log_kind(path) == "bin":
        yield from iter_samples(DataFlashLog(path))
        return
    clock = MavClock()
    for msg in _tlog_messages(Path(path), _TlogState()):
        yield from decode_mavlink(msg, clock)


class _TlogState:
    def __init__(self) -> None:
        self.bad = 0
        self.messages = 0


def _tlog_messages(path: Path, state: _TlogState) -> Iterator[Any]:
    """pymavlink messages of a tlog; bad packets counted. Bounded by the file size."""
    from pymavlink import mavutil  # heavy import, only for tlogs

    conn = mavutil.mavlink_connection(str(path), robust_parsing=True)
    try:
        budget = os.path.getsize(path) + 16  # every message consumes at least one byte
        for _ in range(budget):
            msg = conn.recv_match(blocking=False)
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                state.bad += 1
                continue
            state.messages += 1
            yield msg
    finally:
        conn.close()


def _load_tlog(path: Path) -> LogData:
    clock = MavClock()
    state = _TlogState()
    samples: list[Sample] = []
    counts: dict[str, int] = {}
    params: dict[str, float] = {}
    records: list[tuple[float, str, float]] = []
    messages: list[tuple[float, str]] = []
    firmware = ""
    for msg in _tlog_messages(path, state):
        kind = msg.get_type()
        counts[kind] = counts.get(kind, 0) + 1
        samples.extend(decode_mavlink(msg, clock))
        if kind == "PARAM_VALUE":
            params[str(msg.param_id)] = float(msg.param_value)
            records.append((clock.now(), str(msg.param_id), float(msg.param_value)))
        elif kind == "STATUSTEXT":
            text = str(msg.text)
            messages.append((clock.now(), text))
            if not firmware and text.startswith(("ArduCopter", "APM:Copter", "Ardu")):
                firmware = text
    if state.messages == 0:
        raise LogFormatError(f"{path}: no MAVLink message could be read")
    streams = samples_to_streams(samples)
    warnings: list[str] = []
    if state.bad:
        warnings.append(f"skipped {state.bad} corrupt MAVLink packets")
    if clock.dropped:
        warnings.append(f"dropped {clock.dropped} samples with NaN fields or going back in time")
    if clock.reboots:
        warnings.append(f"vehicle rebooted {clock.reboots} times; log time continues")
    if "ekf" not in streams:
        warnings.append("no EKF messages (LOCAL_POSITION_NED): no reference timeline")
    for w in warnings:
        log.warning("%s: %s", path, w)
    duration = clock.now()
    rates = {k: (n - 1) / duration for k, n in counts.items() if n >= 2 and duration > 0}
    return LogData(
        streams=streams,
        params=params,
        param_records=records,
        messages=messages,
        firmware=firmware,
        message_counts=counts,
        message_rates_hz=rates,
        warnings=warnings,
        skipped=state.bad + clock.dropped,
        truncated=False,
    )


def read_bin(path: str | Path) -> LogData:
    """A DataFlash ``.bin`` log decoded into canonical streams (``monitor.logs.decode.decode_log``)."""
    data: LogData = decode_log(DataFlashLog(path))
    return data
