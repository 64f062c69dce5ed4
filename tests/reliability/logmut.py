"""Rewrite fields of the records of one message type in a DataFlash log, in place of the bytes.

``mutate(src, dst, "ESC", fn)``: ``fn(t_s, columns)`` gets each record's log time and its decoded
fields (a dict) and returns the dict to write back (same layout). Used to make the bad-sensor
logs of the reliability tests from the committed simulator fixtures.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from monitor.logs.dataflash import DataFlashLog

Fields = dict[str, Any]


def mutate(src: Path, dst: Path, name: str, fn: Callable[[float, Fields], Fields]) -> Path:
    buf = bytearray(src.read_bytes())
    df = DataFlashLog(bytes(buf))
    fmt = df.formats[name]
    dtype = fmt.dtype(header=True)
    for off in df.offsets(name).tolist():
        rec = np.frombuffer(buf, dtype=dtype, count=1, offset=off).copy()
        cols = {c: rec[c][0].item() for c in fmt.columns}
        t_s = (int(cols["TimeUS"]) - df.t0_us) / 1e6
        new = fn(t_s, dict(cols))
        for c, v in new.items():
            rec[c][0] = v
        buf[off : off + fmt.length] = rec.tobytes()
    dst.write_bytes(bytes(buf))
    return dst


def esc(fn: Callable[[float, int, float], float]) -> Callable[[float, Fields], Fields]:
    """A mutation of the ESC RPM: ``fn(t_s, instance 0-based, rpm) -> rpm``."""

    def apply(t_s: float, cols: Fields) -> Fields:
        cols["RPM"] = fn(t_s, int(cols["Instance"]), float(cols["RPM"]))
        return cols

    return apply
