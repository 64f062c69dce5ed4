"""The record-boundary walk of a DataFlash log: where every record starts, per type.

Private to ``monitor.logs.dataflash`` (``DataFlashLog`` calls it once per file). ``_walk`` steps
through the bytes sequentially: header ``0xA3 0x95``, type byte, length from the FMT records seen
so far; on corrupt bytes it resyncs at the next header of a known type. ``_fast_walk`` finds the
same boundaries with numpy (Python only steps between runs of back-to-back records) and returns
None wherever the two could disagree, so the sequential walk decides. Both return a ``_Walk``:
each type's format versions with their record offsets, plus resync, truncation and trailing-byte
counts. Also here: the FMT-body parsing (``_parse_fmt``, ``_make_fmt``) and ``HEAD``.
"""

from __future__ import annotations

import re
import struct
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from monitor.logs._dfformat import FMT_FORMAT, FMT_LEN, FMT_TYPE, FORMAT_CHARS, Format, decode_text

HEAD = b"\xa3\x95"

_FORMAT_SET = frozenset(FORMAT_CHARS)
_NAME_RE = re.compile(r"[!-~]{1,4}\Z")  # printable ASCII, no space
_COLUMNS_RE = re.compile(r"[A-Za-z_]\w*(,[A-Za-z_]\w*)*\Z", re.ASCII)


_FMT_BODY = struct.Struct("<BB4s16s64s")


# The FMT body as numpy reads it: text fields lose their trailing NULs, which changes nothing
# that ``decode_text`` returns (the text is cut at the first NUL; NUL bytes are valid UTF-8).
_FMT_DTYPE = np.dtype([("t", "u1"), ("l", "u1"), ("n", "S4"), ("f", "S16"), ("c", "S64")])


def _parse_fmt(body: bytes) -> Format | None:
    """A FMT record body (86 bytes) -> Format, or None when it is not a plausible FMT."""
    return _make_fmt(*_FMT_BODY.unpack(body))


def _make_fmt(tid: int, length: int, name_b: bytes, fmt_b: bytes, cols_b: bytes) -> Format | None:
    """The fields of a FMT body -> Format, or None when they are not a plausible FMT."""
    name, fmt, cols = decode_text(name_b), decode_text(fmt_b), decode_text(cols_b)
    if length < 3 or not _NAME_RE.match(name) or not set(fmt) <= _FORMAT_SET:
        return None
    if cols and not _COLUMNS_RE.match(cols):
        return None
    columns = tuple(cols.split(",")) if cols else ()
    if len(set(columns)) != len(columns):
        return None
    return Format(tid, name, length, fmt, columns)


@dataclass
class _Walk:
    """Result of the boundary walk."""

    versions: list[tuple[Format, Any]] = field(default_factory=list)  # (format, offsets)
    resyncs: int = 0
    skipped_bytes: int = 0
    trailing_bytes: int = 0
    truncated: bool = False


def _walk(buf: bytes) -> _Walk:
    """Walk record boundaries. Every iteration advances ``ofs``, so the loop always ends."""
    out = _Walk()
    n = len(buf)
    lengths = [0] * 256
    lengths[FMT_TYPE] = FMT_LEN
    current: dict[int, tuple[Format, list[int]]] = {}
    current[FMT_TYPE] = (FMT_FORMAT, [])
    out.versions.append(current[FMT_TYPE])
    add: list[Any] = [None] * 256  # type id -> append of its current offsets list
    add[FMT_TYPE] = current[FMT_TYPE][1].append
    ofs = 0
    lim = n - 3
    while ofs <= lim:
        if buf[ofs] == 0xA3 and buf[ofs + 1] == 0x95:
            t = buf[ofs + 2]
            size = lengths[t]
            if size:
                end = ofs + size
                if end > n:
                    out.truncated = True
                    break
                add[t](ofs)
                if t == FMT_TYPE:
                    f = _parse_fmt(buf[ofs + 3 : end])
                    if f is not None and f.type_id != FMT_TYPE:
                        old = current.get(f.type_id)
                        if old is None or old[0] != f:
                            current[f.type_id] = (f, [])
                            out.versions.append(current[f.type_id])
                            lengths[f.type_id] = f.length
                            add[f.type_id] = current[f.type_id][1].append
                ofs = end
                continue
        nxt = ofs + 1
        while True:  # next header of a known type; bytes.find always moves forward
            nxt = buf.find(HEAD, nxt)
            if nxt < 0 or nxt > n - 3 or lengths[buf[nxt + 2]]:
                break
            nxt += 1
        if nxt < 0 or nxt > n - 3:
            out.trailing_bytes += n - ofs
            break
        out.resyncs += 1
        out.skipped_bytes += nxt - ofs
        ofs = nxt
    return out


def _fast_walk(buf: bytes, arr: npt.NDArray[np.uint8]) -> _Walk | None:
    """``_walk``'s result, vectorised; None where it might differ (then ``_walk`` decides).

    Lengths come from every FMT in the file at once. Headers of known types are found with numpy;
    consecutive records that end where the next header starts form runs, and Python only steps
    between runs (false headers inside records, corrupt bytes, the end). It gives up when a type
    is defined twice differently, when a defining FMT is off the chain, or a type's first record
    precedes its FMT: the sequential walk handles those."""
    n = len(buf)
    if n < FMT_LEN:
        return None
    a3 = np.flatnonzero(arr[: n - 2] == HEAD[0])
    head = a3[arr[a3 + 1] == HEAD[1]]  # (H,) every header signature
    head_t = arr[head + 2]  # (H,) their type bytes
    fmts = _fmt_table(arr, head[head_t == FMT_TYPE])
    if not fmts:
        return None
    lengths = np.zeros(256, dtype=np.int64)
    lengths[FMT_TYPE] = FMT_LEN
    for tid, (f, _) in fmts.items():
        lengths[tid] = f.length
    head_len = lengths[head_t]  # (H,) record length of each header's type (0: unknown)
    known = head_len > 0
    cand = head[known]  # (M,) offsets of headers of known types
    if len(cand) == 0:
        return None
    out = _Walk()
    runs = _runs(cand, cand + head_len[known], n, out)
    return _by_type(out, cand, head_t[known], runs, fmts)


def _fmt_table(
    arr: npt.NDArray[np.uint8], fmt_at: npt.NDArray[np.intp]
) -> dict[int, tuple[Format, int]] | None:
    """Type id -> (format, offset of its first FMT) from the FMT headers at ``fmt_at``; None when
    a type is defined twice differently."""
    n = arr.shape[0]
    fmts: dict[int, tuple[Format, int]] = {}
    fmt_at = fmt_at[fmt_at <= n - FMT_LEN]  # complete FMT records
    at = np.ndarray((n - FMT_LEN + 1,), dtype=_FMT_DTYPE, buffer=arr, offset=3, strides=(1,))
    for p, body in zip(fmt_at.tolist(), at[fmt_at].tolist(), strict=True):
        f = _make_fmt(*body)
        if f is not None and f.type_id != FMT_TYPE:
            if f.type_id in fmts and fmts[f.type_id][0] != f:
                return None
            fmts.setdefault(f.type_id, (f, p))
    return fmts


def _runs(
    cand: npt.NDArray[np.intp], nxt: npt.NDArray[np.int64], n: int, out: _Walk
) -> list[tuple[int, int]]:
    """Runs ``(first, last)`` of candidate headers ``cand`` (M,) that chain (each record ends,
    at ``nxt``, where the next starts), in log order; resyncs, truncation and trailing bytes
    are counted in ``out``."""
    m = len(cand)
    good = np.zeros(m, dtype=bool)
    good[:-1] = nxt[:-1] == cand[1:]
    ends = np.flatnonzero(~good)  # (K,) last node of each run; good[-1] is False
    runs: list[tuple[int, int]] = []
    i = 0
    if cand[0] > 0:
        out.resyncs, out.skipped_bytes = 1, int(cand[0])
    for _ in range(m):  # each step moves to a later run, so at most m steps
        b = int(ends[np.searchsorted(ends, i)])
        runs.append((i, b))
        q = int(nxt[b])
        if q > n:  # record b is cut short: the run ends before it
            out.truncated = True
            runs[-1] = (i, b - 1)
            break
        k = int(np.searchsorted(cand, q))
        if k < m and int(cand[k]) == q:
            i = k
            continue
        if q > n - 3:
            break
        k = int(np.searchsorted(cand, q, side="right"))
        if k >= m:
            out.trailing_bytes = n - q
            break
        out.resyncs += 1
        out.skipped_bytes += int(cand[k]) - q
        i = k
    return runs


def _by_type(
    out: _Walk,
    cand: npt.NDArray[np.intp],
    cand_t: npt.NDArray[np.uint8],
    runs: list[tuple[int, int]],
    fmts: dict[int, tuple[Format, int]],
) -> _Walk | None:
    """``out`` with the record offsets of each format version, log order within a type; None
    when a defining FMT is off the chain or a type's first record precedes its FMT."""
    idx = np.concatenate([np.arange(a, b + 1, dtype=np.int64) for a, b in runs])
    chain = cand[idx]  # (R,) record offsets in log order
    types = cand_t[idx]
    order = np.argsort(types, kind="stable")
    by_type = chain[order]  # (R,) record offsets grouped by type, log order within a type
    bounds = [0, *np.cumsum(np.bincount(types, minlength=256)).tolist()]
    fmt_offs = by_type[bounds[FMT_TYPE] : bounds[FMT_TYPE + 1]]
    out.versions.append((FMT_FORMAT, fmt_offs))
    on_chain = set(fmt_offs.tolist())
    for tid, (f, p) in sorted(fmts.items(), key=lambda kv: kv[1][1]):
        offs = by_type[bounds[tid] : bounds[tid + 1]]
        if p not in on_chain or (len(offs) and int(offs[0]) < p):
            return None
        out.versions.append((f, offs))
    return out
