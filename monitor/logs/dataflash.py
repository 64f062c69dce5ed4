"""ArduPilot DataFlash ``.bin`` logs: a fast reader and a writer sharing one format-character table.

Reading
-------
``DataFlashLog(path_or_bytes)`` walks the record boundaries once (header ``0xA3 0x95``, type byte,
length from the log's own FMT records, which may appear anywhere in the file), collects the file
offsets of every record per type (the walk: ``monitor.logs._dfwalk``), then decodes each type at once
with a numpy structured dtype. Every ArduCopter generation therefore works (3.4 NKF1 to 4.7 float
ATT). Values follow pymavlink's ``DFReader`` exactly: ``c C e E`` are divided by 100, ``L`` by 1e7
(degrees), ``f``/``g`` become float64 (exactly), integers stay integers, strings are decoded like
pymavlink (UTF-8, else Latin-1, cut at the first NUL), ``a`` is 32 int16.

* ``.formats`` name -> ``Format``; ``.counts`` name -> records; ``.columns(name)`` -> dict of arrays;
  ``.offsets(name)`` file offsets (log order); ``.units(name)`` column -> (unit, multiplier) from
  FMTU/UNIT/MULT where present.
* ``.params`` (PARM, last value wins), ``.messages`` [(t_s, text)] from MSG, ``.firmware``.
* ``.t0_us``: TimeUS of the first timestamped record; log time ``t_s = (TimeUS - t0_us) / 1e6``.
* Bad input: corrupt bytes are skipped up to the next header of a known type (``resyncs``,
  ``skipped_bytes``, one warning); a truncated final record sets ``truncated`` (every complete
  record is kept); records of a type whose FMT does not fit its length are counted in
  ``undecodable``; ``time_backwards`` counts per type records whose TimeUS is smaller than the
  previous one (kept here; ``monitor.logs.decode`` drops them from the canonical streams). Each problem is
  also a line in ``warnings``. No FMT at all raises ``LogFormatError``.

Writing
-------
``DataFlashWriter`` (defined in ``monitor.logs._dfformat`` with the format-character table, and
importable from here) writes what ArduPilot writes; see its module docstring.
"""

from __future__ import annotations

import logging
import re
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.errors import LogFormatError
from monitor.logs._dfformat import (
    FMT_LEN,
    FMT_TYPE,
    FMTU_TYPE,
    FORMAT_CHARS,
    MULT_TYPE,
    MULTIPLIERS,
    STRING_CHARS,
    UNIT_TYPE,
    UNITS,
    DataFlashWriter,
    Format,
    decode_text,
    record_size,
)

# HEAD is defined with the walk but stays part of this module's public API (__all__)
from monitor.logs._dfwalk import HEAD, _fast_walk, _walk

__all__ = [
    "FMTU_TYPE",
    "FMT_LEN",
    "FMT_TYPE",
    "FORMAT_CHARS",
    "HEAD",
    "MULTIPLIERS",
    "MULT_TYPE",
    "STRING_CHARS",
    "TRAILER_BYTES",
    "UNITS",
    "UNIT_TYPE",
    "DataFlashLog",
    "DataFlashWriter",
    "Format",
    "record_size",
]

log = logging.getLogger(__name__)

TRAILER_BYTES = 528  # block logs may end in this much padding; pymavlink uses the same bound

_METADATA = frozenset({"FMT", "FMTU", "UNIT", "MULT", "PARM", "MSG", "FILE", "VER"})
_FIRMWARE_RE = re.compile(r"(Ardu\w+|APM:\w+)\s+V?\d+\.\d+")


class DataFlashLog:
    """A DataFlash log, indexed once; each type decoded on first use (see the module docstring)."""

    def __init__(self, source: str | Path | bytes, name: str | None = None) -> None:
        if isinstance(source, bytes):
            buf, self.name = source, name or "<bytes>"
        else:
            self.name = name or str(source)
            try:
                buf = Path(source).read_bytes()
            except OSError as exc:
                raise LogFormatError(f"{self.name}: cannot read ({exc.strerror})") from exc
        if not buf:
            raise LogFormatError(f"{self.name}: empty file")
        self._buf = np.frombuffer(buf, dtype=np.uint8)
        w = _fast_walk(buf, self._buf) or _walk(buf)
        self.resyncs, self.skipped_bytes, self.truncated = w.resyncs, w.skipped_bytes, w.truncated
        self.trailing_bytes = w.trailing_bytes
        self._versions: dict[str, list[tuple[Format, npt.NDArray[np.int64]]]] = {}
        for f, offs in w.versions:
            self._versions.setdefault(f.name, []).append((f, np.asarray(offs, dtype=np.int64)))
        self.formats: dict[str, Format] = {n: v[-1][0] for n, v in self._versions.items()}
        self.counts: dict[str, int] = {
            n: sum(len(o) for _, o in v)
            for n, v in self._versions.items()
            if sum(len(o) for _, o in v)
        }
        if len(self.formats) <= 1 or self.counts.get("FMT", 0) == 0:
            raise LogFormatError(f"{self.name}: not a DataFlash log (no valid FMT records)")
        self._cache: dict[str, dict[str, npt.NDArray[Any]]] = {}
        self._times: dict[str, npt.NDArray[np.uint64]] = {}
        self.undecodable: dict[str, int] = {}
        self.time_backwards: dict[str, int] = {}
        self.warnings: list[str] = []
        self._back: dict[str, int] = {}  # name -> records going back in time
        self._span: dict[str, tuple[int, int]] = {}  # name -> (min, max) TimeUS, 2+ records
        self.t0_us = self._gather_times()
        self._check()
        self.params = self._params()
        self.messages = self._messages()
        self.firmware = next((m for _, m in self.messages if _FIRMWARE_RE.search(m)), "")

    # -- integrity -----------------------------------------------------------------------------
    def _check(self) -> None:
        if self.resyncs:
            self.warnings.append(
                f"skipped {self.skipped_bytes} corrupt bytes in {self.resyncs} places (resynced)"
            )
        if self.truncated:
            self.warnings.append("log truncated: the final record is incomplete and was dropped")
        if self.trailing_bytes >= TRAILER_BYTES:
            self.warnings.append(f"{self.trailing_bytes} unreadable bytes at the end of the log")
        for name, versions in self._versions.items():
            bad = sum(len(o) for f, o in versions if not f.decodable)
            if bad:
                self.undecodable[name] = bad
                self.warnings.append(f"{bad} {name} records undecodable (FMT does not fit length)")
        for name, back in self._back.items():
            if name not in _METADATA:
                self.time_backwards[name] = back
                self.warnings.append(f"{back} {name} records go back in time")
        for line in self.warnings:
            log.warning("%s: %s", self.name, line)

    @property
    def skipped(self) -> int:
        """Corrupt places plus undecodable records: what a reader counts as skipped."""
        return self.resyncs + sum(self.undecodable.values())

    def _gather_times(self) -> int:
        """TimeUS of every type that starts with it, in one gather (8 bytes per record).

        Also counts per type the records whose TimeUS is below the previous one (``_back``) and
        returns the TimeUS of the first timestamped record in the file (0 if none): t0_us."""
        names = [k for k in self.counts if self._has_time(k)]
        offs = [self.offsets(k) for k in names]
        if not names:
            return 0
        flat = np.concatenate(offs)
        t = self._take("<u8", 3, flat).astype(np.uint64)
        lens = np.array([len(o) for o in offs], dtype=np.int64)
        ends = np.cumsum(lens)
        self._times.update(zip(names, np.split(t, ends[:-1]), strict=True))
        seg = np.repeat(np.arange(len(names)), lens)  # (R,) which type each record is
        down = (t[1:] < t[:-1]) & (seg[1:] == seg[:-1])
        back = np.bincount(seg[1:][down], minlength=len(names))
        self._back = {k: b for k, b in zip(names, back.tolist(), strict=True) if b}
        full = lens > 0
        starts = (ends - lens)[full]
        if not len(starts):
            return 0
        lo, hi = np.minimum.reduceat(t, starts).tolist(), np.maximum.reduceat(t, starts).tolist()
        spans = zip(lo, hi, strict=True)
        kept = [(k, n) for k, n in zip(names, lens.tolist(), strict=True) if n]
        for (k, n), span in zip(kept, spans, strict=True):
            if n >= 2:
                self._span[k] = span
        return int(t[starts[np.argmin(flat[starts])]])

    def _take(self, dtype: npt.DTypeLike, start: int, offs: npt.NDArray[np.int64]) -> Any:
        """The value of ``dtype`` at byte ``offset + start`` of each record at ``offs``: (n,).

        A view of the file with one (unaligned) item at every byte offset, indexed by the
        offsets: a single gather of the bytes wanted, no index array per byte."""
        dt = np.dtype(dtype)
        count = self._buf.shape[0] - start - dt.itemsize + 1
        if count <= 0 or offs.shape[0] == 0:
            return np.zeros(0, dtype=dt)
        at = np.ndarray((count,), dtype=dt, buffer=self._buf, offset=start, strides=(1,))
        return at[offs]

    def _has_time(self, name: str) -> bool:
        f = self.formats[name]
        return f.columns[:1] == ("TimeUS",) and f.fmt[:1] == "Q" and f.decodable

    def time_span_us(self, name: str) -> tuple[int, int] | None:
        """(smallest, largest) TimeUS of ``name``'s decodable records; None if fewer than two."""
        return self._span.get(name)

    def time_us(self, name: str) -> npt.NDArray[np.uint64] | None:
        """TimeUS of every decodable record of ``name`` (first column, 'Q'), without a full decode."""
        if name not in self.formats or not self._has_time(name):
            return None
        if name not in self._times:  # a type without records: _gather_times skipped it
            self._times[name] = self._take("<u8", 3, self.offsets(name)).astype(np.uint64)
        return self._times[name]

    # -- access --------------------------------------------------------------------------------
    def __contains__(self, name: str) -> bool:
        return self.counts.get(name, 0) > 0

    def offsets(self, name: str) -> npt.NDArray[np.int64]:
        """File offsets of the decodable records of ``name``, in log order."""
        parts = [o for f, o in self._versions.get(name, []) if f.decodable and len(o)]
        if not parts:
            return np.zeros(0, dtype=np.int64)
        return parts[0] if len(parts) == 1 else np.sort(np.concatenate(parts))

    def columns(self, name: str) -> dict[str, npt.NDArray[Any]]:
        """Every column of ``name`` as an array (values as pymavlink's DFReader returns them).

        A type redefined mid-log with other columns keeps the columns of its latest definition;
        records of older definitions fill only the columns they share (others are 0)."""
        if name in self._cache:
            return self._cache[name]
        versions = [(f, o) for f, o in self._versions.get(name, []) if f.decodable and len(o)]
        if not versions:
            return (
                {c: np.zeros(0) for c in self.formats[name].columns} if name in self.formats else {}
            )
        decoded = [(self._decode(f, o), o) for f, o in versions]
        if len(decoded) == 1:
            cols = decoded[0][0]
        else:
            order = np.argsort(np.concatenate([o for _, o in decoded]), kind="stable")
            cols = {}
            for c in versions[-1][0].columns:
                last = decoded[-1][0][c]
                parts = [
                    d[c] if c in d and _compatible(d[c], last) else _blank(last, len(o))
                    for d, o in decoded
                ]
                cols[c] = np.concatenate(parts)[order]
        self._cache[name] = cols
        return cols

    def _decode(self, f: Format, offs: npt.NDArray[np.int64]) -> dict[str, npt.NDArray[Any]]:
        rec = self._take(f.dtype(), 3, offs)
        out: dict[str, npt.NDArray[Any]] = {}
        for col, ch in zip(f.columns, f.fmt, strict=True):
            raw = rec[col]
            div = FORMAT_CHARS[ch][2]
            if div is not None:
                out[col] = raw.astype(np.float64) / div
            elif ch in "fgd":
                with np.errstate(invalid="ignore"):  # a signalling NaN reads as NaN
                    out[col] = raw.astype(np.float64)
            elif ch in STRING_CHARS:
                out[col] = _strings(raw)
            else:
                out[col] = raw.astype(raw.dtype.newbyteorder("="))
        return out

    def units(self, name: str) -> dict[str, tuple[str, float | None]]:
        """Column -> (unit label, multiplier) from the log's FMTU/UNIT/MULT records ({} if none)."""
        if "FMTU" not in self or name not in self.formats:
            return {}
        unit = self._lookup("UNIT", "Label")
        mult = self._lookup("MULT", "Mult")
        fm = self.columns("FMTU")
        tid = self.formats[name].type_id
        hits = np.flatnonzero(fm["FmtType"] == tid)
        if not len(hits):
            return {}
        uids, mids = fm["UnitIds"][hits[-1]], fm["MultIds"][hits[-1]]
        out: dict[str, tuple[str, float | None]] = {}
        for i, col in enumerate(self.formats[name].columns):
            u = str(unit.get(uids[i], "")) if i < len(uids) else ""
            m = mult.get(mids[i]) if i < len(mids) else None
            out[col] = (u, None if m is None else float(m))
        return out

    def _lookup(self, name: str, value: str) -> dict[str, Any]:
        if name not in self:
            return {}
        c = self.columns(name)
        return {
            chr(int(i) & 0xFF): v for i, v in zip(c["Id"].tolist(), c[value].tolist(), strict=True)
        }

    def time_s(self, name: str) -> npt.NDArray[np.float64]:
        """Log time of each record of ``name``: (TimeUS - t0_us) / 1e6."""
        t = self.time_us(name)
        if t is None:
            raise KeyError(f"{name} has no TimeUS column")
        if self.t0_us > np.iinfo(np.int64).max:  # a corrupt first TimeUS: no int64 difference
            return (t.astype(np.float64) - float(self.t0_us)) / 1e6
        return (t.astype(np.int64) - np.int64(self.t0_us)) / 1e6

    @property
    def param_records(self) -> list[tuple[float, str, float]]:
        """Every PARM record in log order as ``(t_s, name, value)``."""
        if "PARM" not in self:
            return []
        c = self.columns("PARM")
        values = c["Value"].astype(float).tolist()
        t = self.time_s("PARM").tolist() if self._has_time("PARM") else []
        times = t if len(t) == len(values) else [0.0] * len(values)
        return list(zip(times, c["Name"].tolist(), values, strict=True))

    def _params(self) -> dict[str, float]:
        if "PARM" not in self:
            return {}
        c = self.columns("PARM")
        name, value = c.get("Name"), c.get("Value")
        if name is None or value is None or value.dtype.kind not in "biuf":
            self.warnings.append("PARM records without a Name and a numeric Value: ignored")
            return {}
        return dict(zip(name.tolist(), value.astype(float).tolist(), strict=True))

    def _messages(self) -> list[tuple[float, str]]:
        if "MSG" not in self or "Message" not in self.formats["MSG"].columns:
            return []
        if self.time_us("MSG") is None:  # a corrupt FMT for MSG without TimeUS
            self.warnings.append("MSG records without TimeUS: ignored")
            return []
        return list(
            zip(self.time_s("MSG").tolist(), self.columns("MSG")["Message"].tolist(), strict=True)
        )


def _strings(raw: npt.NDArray[np.bytes_]) -> npt.NDArray[np.object_]:
    """A string column as pymavlink decodes it (``decode_text``), vectorised for plain ASCII.

    numpy's bytes-to-str cast decodes ASCII only (raising otherwise), which equals UTF-8 there;
    a NUL inside a value (cut there by pymavlink) or a non-ASCII byte takes the per-value path.
    """
    if raw.shape[0] == 0:
        return np.zeros(0, dtype=object)
    raw = np.ascontiguousarray(raw)  # a field of the records: strided
    b = raw.view(np.uint8).reshape(raw.shape[0], raw.dtype.itemsize)  # (n, size) its bytes
    if not np.any((b[:, :-1] == 0) & (b[:, 1:] != 0)):  # no NUL before a non-NUL byte
        try:
            return raw.astype(f"U{raw.dtype.itemsize}").astype(object)
        except UnicodeDecodeError:
            pass  # non-ASCII bytes: UTF-8 or Latin-1 per value, below
    return np.array([decode_text(bytes(v)) for v in raw.tolist()], dtype=object)


def _compatible(a: npt.NDArray[Any], b: npt.NDArray[Any]) -> bool:
    """Columns of two layouts that can share one array (numbers with numbers, same shape)."""
    numeric = "biuf"
    same_kind = a.dtype.kind == b.dtype.kind or (
        a.dtype.kind in numeric and b.dtype.kind in numeric
    )
    return same_kind and a.shape[1:] == b.shape[1:]


def _blank(like: npt.NDArray[Any], n: int) -> npt.NDArray[Any]:
    """n missing values of a column like ``like``: "" for text, 0 for numbers."""
    if like.dtype.kind == "O":
        return np.full(n, "", dtype=object)
    return np.zeros((n, *like.shape[1:]), dtype=like.dtype)
