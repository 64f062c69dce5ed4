"""DataFlash format characters, ArduPilot's unit tables, the FMT layout and the log writer.

Private: ``monitor.logs.dataflash`` re-exports what is public (``FORMAT_CHARS``, ``Format``,
``DataFlashWriter``, ...) and holds the reader. One table (``FORMAT_CHARS``, pymavlink's) serves
both directions, so what the writer writes the reader reads back exactly.

Writing
-------
``DataFlashWriter(path_or_binary_file, start_time_us=0)`` writes what ArduPilot writes: the FMT of
FMT, the FMT and records of UNIT and MULT (ArduPilot's tables ``UNITS``/``MULTIPLIERS``), FMTU::

    w = DataFlashWriter("out.bin", start_time_us=1_000_000)
    w.add_format(100, "ATT", "QccccCCCC", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,ErrRP,ErrYaw",
                 units="sddddhhdh", mults="FBBBBBBBB")   # ArduPilot unit / multiplier id strings
    w.write("ATT", 1_000_000, 0.0, 1.5, 0.0, -2.25, 90.0, 90.0, 0.01, 0.0)
    w.write_many("ATT", {"TimeUS": t_us, "Roll": roll_deg, ...})   # arrays; missing columns are 0
    w.close()                                                      # or use it as a context manager

Values are given as the reader returns them (degrees for ``c`` centidegree fields: the writer
multiplies by 100 and rounds); an integer field that overflows or gets NaN raises ``ValueError``.
``add_format`` checks the type id (0..255, not 128 or the writer's own 177..179), the name (1..4
characters), the format characters and that columns and units match in count. The writer's
FMTU/UNIT/MULT records carry ``start_time_us`` as TimeUS, so log time zero is ``start_time_us``.
"""

from __future__ import annotations

import functools
import struct
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
import numpy.typing as npt

FMT_TYPE = 0x80
FMT_LEN = 89

# Format char -> (numpy dtype, struct char, divisor applied on read or None). pymavlink's table.
FORMAT_CHARS: dict[str, tuple[str, str, float | None]] = {
    "a": ("<i2", "64s", None),  # int16[32]
    "b": ("<i1", "b", None),
    "B": ("<u1", "B", None),
    "g": ("<f2", "e", None),
    "h": ("<i2", "h", None),
    "H": ("<u2", "H", None),
    "i": ("<i4", "i", None),
    "I": ("<u4", "I", None),
    "f": ("<f4", "f", None),
    "d": ("<f8", "d", None),
    "n": ("S4", "4s", None),
    "N": ("S16", "16s", None),
    "Z": ("S64", "64s", None),
    "c": ("<i2", "h", 100.0),
    "C": ("<u2", "H", 100.0),
    "e": ("<i4", "i", 100.0),
    "E": ("<u4", "I", 100.0),
    "L": ("<i4", "i", 1.0e7),
    "M": ("<i1", "b", None),
    "q": ("<i8", "q", None),
    "Q": ("<u8", "Q", None),
}
STRING_CHARS = frozenset("nNZ")

# ArduPilot's AP_Logger/LogStructure.h unit and multiplier tables (id -> label / multiplier).
UNITS: dict[str, str] = {
    "-": "",
    "?": "UNKNOWN",
    "A": "A",
    "a": "Ah",
    "d": "deg",
    "b": "B",
    "B": "B/s",
    "k": "deg/s",
    "D": "deglatitude",
    "e": "deg/s/s",
    "E": "rad/s",
    "G": "Gauss",
    "h": "degheading",
    "i": "A.s",
    "J": "W.s",
    "l": "l",
    "L": "rad/s/s",
    "m": "m",
    "n": "m/s",
    "N": "N",
    "o": "m/s/s",
    "O": "degC",
    "%": "%",
    "S": "satellites",
    "s": "s",
    "q": "rpm",
    "r": "rad",
    "U": "deglongitude",
    "u": "ppm",
    "v": "V",
    "P": "Pa",
    "w": "Ohm",
    "W": "Watt",
    "X": "W.h",
    "y": "l/s",
    "Y": "us",
    "z": "Hz",
    "#": "instance",
}
MULTIPLIERS: dict[str, float] = {
    "-": 0.0,
    "?": 1.0,
    "2": 1e2,
    "1": 1e1,
    "0": 1e0,
    "A": 1e-1,
    "B": 1e-2,
    "C": 1e-3,
    "D": 1e-4,
    "E": 1e-5,
    "F": 1e-6,
    "G": 1e-7,
    "I": 1e-9,
    "!": 3.6,
    "/": 3600.0,
}
FMTU_TYPE, UNIT_TYPE, MULT_TYPE = 177, 178, 179  # the writer's own ids (ArduCopter 4.1 uses these)


@dataclass(frozen=True)
class Format:
    """One FMT record: a message type's layout."""

    type_id: int
    name: str
    length: int  # record length in bytes, header included
    fmt: str
    columns: tuple[str, ...]

    @cached_property
    def decodable(self) -> bool:
        return record_size(self.fmt) == self.length - 3 and len(self.columns) == len(self.fmt)

    def dtype(self, header: bool = False) -> np.dtype[Any]:
        """Packed little-endian structured dtype of the record body (with the 3 header bytes)."""
        return record_dtype(self.columns, self.fmt, header)


@functools.lru_cache(maxsize=1024)
def record_dtype(columns: tuple[str, ...], fmt: str, header: bool) -> np.dtype[Any]:
    """Packed structured dtype of a record (``header``: with the fields _h1, _h2, _t first)."""
    names: list[str] = ["_h1", "_h2", "_t"] if header else []
    formats: list[Any] = ["u1", "u1", "u1"] if header else []
    for col, ch in zip(columns, fmt, strict=True):
        base = FORMAT_CHARS[ch][0]
        names.append(col)
        formats.append((base, (32,)) if ch == "a" else base)
    return np.dtype({"names": names, "formats": formats})


_CHAR_SIZE: dict[str, int] = {c: struct.calcsize("<" + v[1]) for c, v in FORMAT_CHARS.items()}


def record_size(fmt: str) -> int:
    """Body size in bytes of a record of format ``fmt`` (-1 for an unknown character).

    Packed little-endian (no padding), so the sum of the characters' sizes."""
    try:
        return sum([_CHAR_SIZE[c] for c in fmt])
    except KeyError:
        return -1


def decode_text(raw: bytes) -> str:
    """pymavlink's string semantics: decode the whole field, then cut at the first NUL."""
    if raw.isascii():  # UTF-8 of ASCII is ASCII: cutting the bytes first gives the same text
        cut = raw.find(b"\0")
        return (raw if cut < 0 else raw[:cut]).decode("ascii")
    try:
        s = raw.decode("utf-8")
    except UnicodeDecodeError:
        s = raw.decode("ISO-8859-1")
    cut = s.find("\0")
    return s if cut < 0 else s[:cut]


FMT_FORMAT = Format(
    FMT_TYPE, "FMT", FMT_LEN, "BBnNZ", ("Type", "Length", "Name", "Format", "Columns")
)

# -- writer ---------------------------------------------------------------------------------------
_INT_RANGES = {
    k: (np.iinfo(np.dtype(v[0])).min, np.iinfo(np.dtype(v[0])).max)
    for k, v in FORMAT_CHARS.items()
    if k not in STRING_CHARS and k not in "afgd"
}


class DataFlashWriter:
    """Writes a DataFlash log that ArduPilot tools and pymavlink read (see the module docstring)."""

    def __init__(self, file: str | Path | IO[bytes], start_time_us: int = 0) -> None:
        self._own = not hasattr(file, "write")
        self._fh: IO[bytes] = open(file, "wb") if self._own else file  # type: ignore[arg-type, assignment]  # noqa: SIM115
        self._formats: dict[str, Format] = {}
        self._ids: set[int] = set()
        self.start_time_us = int(start_time_us)
        self._fmt(FMT_FORMAT)
        self._fmt(Format(UNIT_TYPE, "UNIT", 76, "QbZ", ("TimeUS", "Id", "Label")))
        self._fmt(Format(MULT_TYPE, "MULT", 20, "Qbd", ("TimeUS", "Id", "Mult")))
        self._fmt(
            Format(FMTU_TYPE, "FMTU", 44, "QBNN", ("TimeUS", "FmtType", "UnitIds", "MultIds"))
        )
        t = self.start_time_us
        for uid, label in UNITS.items():
            self.write("UNIT", t, ord(uid), label)
        for mid, mult in MULTIPLIERS.items():
            self.write("MULT", t, ord(mid), mult)

    def _fmt(self, f: Format) -> None:
        self._formats[f.name] = f
        self._ids.add(f.type_id)
        self.write("FMT", f.type_id, f.length, f.name, f.fmt, ",".join(f.columns))

    def add_format(
        self,
        type_id: int,
        name: str,
        fmt: str,
        columns: str | Sequence[str],
        units: str | None = None,
        mults: str | None = None,
    ) -> Format:
        """Define a message type (writes its FMT, and FMTU when ``units``/``mults`` are given)."""
        cols = tuple(columns.split(",")) if isinstance(columns, str) else tuple(columns)
        if not 0 <= type_id <= 255 or type_id in self._ids:
            raise ValueError(f"type id {type_id} is out of range or already used")
        if name in self._formats or not 1 <= len(name) <= 4:
            raise ValueError(f"message name {name!r} is already defined or not 1..4 characters")
        if any(c not in FORMAT_CHARS for c in fmt) or len(cols) != len(fmt) or len(fmt) > 16:
            raise ValueError(f"{name}: format {fmt!r} does not fit columns {cols}")
        for ids, table in ((units, UNITS), (mults, MULTIPLIERS)):
            if ids is not None and (len(ids) != len(cols) or any(i not in table for i in ids)):
                raise ValueError(f"{name}: unit/multiplier ids {ids!r} do not fit the columns")
        f = Format(type_id, name, record_size(fmt) + 3, fmt, cols)
        self._fmt(f)
        if units is not None or mults is not None:
            u, m = units or "-" * len(cols), mults or "-" * len(cols)
            self.write("FMTU", self.start_time_us, type_id, u, m)
        return f

    def write(self, name: str, *values: Any) -> None:
        """Write one record; values in column order, as the reader returns them."""
        f = self._formats[name]
        if len(values) != len(f.columns):
            raise ValueError(f"{name}: {len(values)} values for {len(f.columns)} columns")
        self.write_many(name, {c: [v] for c, v in zip(f.columns, values, strict=True)})

    def write_many(self, name: str, columns: Mapping[str, Any]) -> None:
        """Write len(arrays) records at once from column arrays (columns not given are 0)."""
        f = self._formats.get(name)
        if f is None:
            raise ValueError(f"{name}: no format defined (call add_format first)")
        unknown = set(columns) - set(f.columns)
        if unknown:
            raise ValueError(f"{name}: unknown columns {sorted(unknown)}")
        lens = {int(np.shape(v)[0]) if np.ndim(v) else 1 for v in columns.values()}
        if len(lens) != 1:
            raise ValueError(f"{name}: column arrays differ in length {sorted(lens)}")
        n = lens.pop()
        dt = f.dtype(header=True)
        rec = np.zeros(n, dtype=dt)
        rec["_h1"], rec["_h2"], rec["_t"] = 0xA3, 0x95, f.type_id
        for col, ch in zip(f.columns, f.fmt, strict=True):
            if col in columns:
                rec[col] = _encode(name, col, ch, columns[col], n)
        self._fh.write(rec.tobytes())

    def close(self) -> None:
        self._fh.flush()
        if self._own:
            self._fh.close()

    def __enter__(self) -> DataFlashWriter:
        return self

    def __exit__(
        self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()


def _encode(name: str, col: str, ch: str, values: Any, n: int) -> npt.NDArray[Any]:
    """Column values (reader units) -> raw field values, refusing overflow and NaN in integers."""
    if ch in STRING_CHARS:
        size = int(FORMAT_CHARS[ch][0][1:])
        strs = np.atleast_1d(np.asarray(values, dtype=object))
        return np.array([str(s).encode("utf-8")[:size] for s in strs.tolist()], dtype=f"S{size}")
    if ch == "a":
        return np.asarray(values, dtype=np.int16).reshape(n, 32)
    target = np.dtype(FORMAT_CHARS[ch][0])
    if ch in "fgd":
        return np.atleast_1d(np.asarray(values, dtype=np.float64)).astype(target)
    div = FORMAT_CHARS[ch][2]
    v = np.atleast_1d(np.asarray(values, dtype=np.float64 if div is not None else None))
    if v.dtype.kind == "f" and div is None and not isinstance(values, np.ndarray):
        obj = np.atleast_1d(np.asarray(values, dtype=object))
        if all(isinstance(x, int | np.integer) for x in obj.tolist()):
            v = obj  # Python ints that numpy would turn into floats (a full uint64)
    lo, hi = _INT_RANGES[ch]
    if v.dtype.kind == "O":  # Python ints beyond int64 (a full uint64)
        if any(not lo <= int(x) <= hi for x in v.tolist()):
            raise ValueError(f"{name}.{col}: value outside [{lo}, {hi}] for format {ch!r}")
        return np.array([int(x) for x in v.tolist()], dtype=target)
    if v.dtype.kind == "f":
        if not np.all(np.isfinite(v)):
            raise ValueError(f"{name}.{col}: NaN or infinite value in an integer field")
        v = np.rint(v * div) if div is not None else np.rint(v)
        if np.any(v < float(lo)) or np.any(v > float(hi)):
            raise ValueError(f"{name}.{col}: value outside [{lo}, {hi}] for format {ch!r}")
    elif np.any(v < lo) or np.any(v > hi):
        raise ValueError(f"{name}.{col}: value outside [{lo}, {hi}] for format {ch!r}")
    return v.astype(target)
