"""DataFlash reader and writer: real logs of every generation, pymavlink round trip, format table."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader

from monitor.errors import LogFormatError
from monitor.logs._dfwalk import _fast_walk, _walk
from monitor.logs.dataflash import (
    FORMAT_CHARS,
    DataFlashLog,
    DataFlashWriter,
    record_size,
)

ALL_CHARS = "bBhHiIqQfdnNZcCeELMg"


def _write_all_chars(path: Path) -> dict[str, list[object]]:
    """A log with one message type using every numeric/string format char, three records."""
    cols = ["C" + ch if ch.isupper() else "L" + ch for ch in ALL_CHARS]
    values: dict[str, list[object]] = {
        "Lb": [-128, 0, 127],
        "CB": [0, 1, 255],
        "Lh": [-32768, -1, 32767],
        "CH": [0, 2, 65535],
        "Li": [-(2**31), 5, 2**31 - 1],
        "CI": [0, 7, 2**32 - 1],
        "Lq": [-(2**63), 0, 2**63 - 1],
        "CQ": [0, 123456789012, 2**64 - 1],
        "Lf": [0.1, -1.5, float("nan")],
        "Ld": [1e-300, 2.5, -3.0],
        "Ln": ["ab", "abcd", ""],
        "CN": ["PARAM_NAME_16CHR", "x", ""],
        "CZ": ["ArduCopter V4.7", "", "z"],
        "Lc": [-327.68, 1.23, 327.67],
        "CC": [0.0, 359.99, 655.35],
        "Le": [-1.5, 0.01, 2e7],
        "CE": [0.0, 4e7, 0.5],
        "CL": [-35.3632621, 149.1652374, 0.0],
        "CM": [0, 3, 127],
        "Lg": [0.5, -2.0, 1024.0],
    }
    with DataFlashWriter(path, start_time_us=5) as w:
        w.add_format(200, "ALL", "Q" + ALL_CHARS[:15], ["TimeUS", *cols[:15]])
        w.add_format(201, "ALL2", "Q" + ALL_CHARS[15:], ["TimeUS", *cols[15:]])
        w.write_many("ALL", {"TimeUS": [10, 20, 30], **{c: values[c] for c in cols[:15]}})
        w.write_many("ALL2", {"TimeUS": [10, 20, 30], **{c: values[c] for c in cols[15:]}})
    return values


def _pymavlink_rows(path: Path, types: list[str]) -> dict[str, list[dict[str, object]]]:
    reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
    out: dict[str, list[dict[str, object]]] = {}
    while (m := reader.recv_match(type=types)) is not None:
        out.setdefault(m.get_type(), []).append(m.to_dict())
    reader.close()
    return out


def _same(a: object, b: object) -> bool:
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


def test_format_table_covers_pymavlink() -> None:
    assert set(DFReader.FORMAT_TO_STRUCT) == set(FORMAT_CHARS)
    for ch, (_, sfmt, div) in FORMAT_CHARS.items():
        p_struct, p_mul, _ = DFReader.FORMAT_TO_STRUCT[ch]
        assert sfmt == p_struct, ch
        assert (div is None) == (p_mul is None) and (div is None or math.isclose(1 / div, p_mul))


def test_writer_round_trip_every_char_matches_pymavlink(tmp_path: Path) -> None:
    path = tmp_path / "all.bin"
    _write_all_chars(path)
    df = DataFlashLog(path)
    assert df.counts["ALL"] == 3 and df.counts["ALL2"] == 3 and not df.warnings
    rows = _pymavlink_rows(path, ["ALL", "ALL2"])
    for name in ("ALL", "ALL2"):
        cols = df.columns(name)
        assert len(rows[name]) == 3
        for c in df.formats[name].columns:
            ours = cols[c].tolist()
            theirs = [r[c] for r in rows[name]]
            assert all(_same(a, b) for a, b in zip(theirs, ours, strict=True)), (c, theirs, ours)
    assert df.columns("ALL")["Lc"].tolist() == [-327.68, 1.23, 327.67]
    assert df.t0_us == 5  # the writer's UNIT/MULT/FMTU records come first


def test_writer_units_read_back_and_in_pymavlink(tmp_path: Path) -> None:
    path = tmp_path / "u.bin"
    with DataFlashWriter(path, start_time_us=100) as w:
        w.add_format(105, "RATE", "Qfff", "TimeUS,R,P,Y", units="skkk", mults="F000")
        w.write("RATE", 200, 1.0, 2.0, 3.0)
    df = DataFlashLog(path)
    assert df.units("RATE") == {
        "TimeUS": ("s", 1e-6),
        "R": ("deg/s", 1.0),
        "P": ("deg/s", 1.0),
        "Y": ("deg/s", 1.0),
    }
    reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
    m = reader.recv_match(type="RATE")
    reader.close()
    assert m is not None and m.fmt.get_unit("R") == "deg/s"


@pytest.mark.parametrize("ascii_only", [True, False])
def test_strings_decode_like_pymavlink(tmp_path: Path, ascii_only: bool) -> None:
    """The vectorised ASCII path and the per-value path (NUL inside, UTF-8, a cut UTF-8 sequence
    that pymavlink reads as Latin-1) both give pymavlink's strings."""
    texts = ["PARAM_NAME_16CHR", "", "x", "ab\0cd"]
    if not ascii_only:
        texts += ["Motor é", "abcé" + "a" * 11 + "é"]  # UTF-8 cut at 4 and at 16 bytes
    path = tmp_path / "strings.bin"
    with DataFlashWriter(path) as w:
        w.add_format(200, "STR", "QNn", "TimeUS,Name,Tag")
        w.write_many("STR", {"TimeUS": list(range(len(texts))), "Name": texts, "Tag": texts})
    cols = DataFlashLog(path).columns("STR")
    rows = _pymavlink_rows(path, ["STR"])["STR"]
    assert cols["Name"].tolist() == [r["Name"] for r in rows]
    assert cols["Tag"].tolist() == [r["Tag"] for r in rows]
    assert cols["Name"][3] == "ab" and all(type(v) is str for v in cols["Name"].tolist())
    if not ascii_only:
        assert cols["Tag"][5] == "abc\xc3" and cols["Name"][4] == "Motor é"  # Latin-1, UTF-8


def test_writer_refuses_bad_values(tmp_path: Path) -> None:
    with DataFlashWriter(tmp_path / "bad.bin") as w:
        w.add_format(100, "ATT", "Qc", "TimeUS,Roll")
        with pytest.raises(ValueError, match="outside"):
            w.write("ATT", 1, 400.0)  # 40000 centidegrees does not fit int16
        with pytest.raises(ValueError, match="NaN"):
            w.write("ATT", 1, float("nan"))
        with pytest.raises(ValueError, match="already"):
            w.add_format(100, "XXX", "Q", "TimeUS")
        with pytest.raises(ValueError, match="does not fit"):
            w.add_format(101, "YYY", "Qf", "TimeUS")
        with pytest.raises(ValueError, match="unknown columns"):
            w.write_many("ATT", {"Pitch": [1.0]})


def test_write_many_equals_write(tmp_path: Path) -> None:
    t = np.arange(50, dtype=np.int64) * 2500
    roll = np.linspace(-30, 30, 50)
    for i, mode in enumerate(("one", "many")):
        with DataFlashWriter(tmp_path / f"{mode}.bin") as w:
            w.add_format(100, "ATT", "Qcf", "TimeUS,Roll,Yaw")
            if mode == "one":
                for k in range(50):
                    w.write("ATT", int(t[k]), float(roll[k]), float(k))
            else:
                w.write_many("ATT", {"TimeUS": t, "Roll": roll, "Yaw": np.arange(50.0)})
        assert i < 2
    assert (tmp_path / "one.bin").read_bytes() == (tmp_path / "many.bin").read_bytes()


def test_fmt_written_mid_log_and_redefined(tmp_path: Path) -> None:
    """ArduPilot 4.x writes a type's FMT just before its first record; walking must follow."""
    path = tmp_path / "mid.bin"
    with DataFlashWriter(path) as w:
        w.add_format(100, "AAA", "QB", "TimeUS,V")
        w.write("AAA", 1, 7)
        w.add_format(101, "BBB", "Qf", "TimeUS,X")
        w.write("BBB", 2, 1.5)
        w.write("AAA", 3, 8)
    df = DataFlashLog(path)
    assert df.columns("AAA")["V"].tolist() == [7, 8]
    assert df.columns("BBB")["X"].tolist() == [1.5]
    assert df.offsets("AAA")[0] < df.offsets("BBB")[0] < df.offsets("AAA")[1]


def test_not_dataflash_raises() -> None:
    with pytest.raises(LogFormatError, match="empty"):
        DataFlashLog(b"")
    with pytest.raises(LogFormatError, match="not a DataFlash"):
        DataFlashLog(b"hello world, this is a text file\n" * 100)


def test_every_real_log_parses(real_logs_dir: Path) -> None:
    paths = sorted(real_logs_dir.glob("*.bin"))
    assert len(paths) == 12
    for p in paths:
        df = DataFlashLog(p)
        assert df.resyncs == 0 and not df.undecodable, p.name
        assert df.counts["ATT"] > 300 and df.counts["RATE"] > 300 and df.counts["RCOU"] > 300
        ekf = "XKF1" if "XKF1" in df else "NKF1"
        assert df.counts[ekf] >= df.counts["ATT"] - 2, p.name
        assert "Ardu" in df.firmware or "APM:Copter" in df.firmware, p.name
        assert "FRAME_CLASS" in df.params or "FRAME" in df.params, p.name
        roll = df.columns("ATT")["Roll"]
        assert roll.dtype == np.float64 and np.all(np.abs(roll) <= 180.0)
        if "hexa" in p.name:
            assert sorted(set(df.columns("ESC")["Instance"].tolist())) == [0, 1, 2, 3, 4, 5]


def _fmt_record(tid: int, name: str, fmt: str, cols: str) -> bytes:
    length = 3 + record_size(fmt)
    body = struct.pack("<BB4s16s64s", tid, length, name.encode(), fmt.encode(), cols.encode())
    return b"\xa3\x95\x80" + body


def test_fmt_redefined_mid_log(tmp_path: Path) -> None:
    """A type id redefined with another layout: records follow the FMT in force (sequential walk)."""
    raw = (
        _fmt_record(100, "AAA", "QB", "TimeUS,V")
        + b"\xa3\x95\x64"
        + struct.pack("<QB", 1, 7)
        + _fmt_record(100, "AAA", "Qf", "TimeUS,V")
        + b"\xa3\x95\x64"
        + struct.pack("<Qf", 2, 2.5)
    )
    buf = np.frombuffer(raw, dtype=np.uint8)
    assert _fast_walk(raw, buf) is None  # the vectorised walk declines, the sequential one decides
    df = DataFlashLog(raw)
    assert df.columns("AAA")["V"].tolist() == [7.0, 2.5]
    assert df.columns("AAA")["TimeUS"].tolist() == [1, 2]
    text = (
        raw
        + _fmt_record(100, "AAA", "QZ", "TimeUS,V")
        + b"\xa3\x95\x64"
        + struct.pack("<Q64s", 3, b"hi")
    )
    assert DataFlashLog(text).columns("AAA")["V"].tolist() == [
        "",
        "",
        "hi",
    ]  # text replaces numbers


def _walks_agree(raw: bytes) -> None:
    fast = _fast_walk(raw, np.frombuffer(raw, dtype=np.uint8))
    slow = _walk(raw)
    assert fast is not None
    assert (fast.resyncs, fast.skipped_bytes, fast.trailing_bytes, fast.truncated) == (
        slow.resyncs,
        slow.skipped_bytes,
        slow.trailing_bytes,
        slow.truncated,
    )
    assert [f for f, _ in fast.versions] == [f for f, _ in slow.versions]
    for (_, a), (_, b) in zip(fast.versions, slow.versions, strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))


def test_fast_walk_equals_sequential_walk(real_logs_dir: Path) -> None:
    """On real logs, and on copies with a corrupt block, junk headers, a cut end and padding."""
    rng = np.random.default_rng(11)
    for p in sorted(real_logs_dir.glob("*.bin"))[::3]:
        raw = p.read_bytes()
        _walks_agree(raw)
        spoilt = bytearray(raw)
        for _ in range(5):
            at = int(rng.integers(10_000, len(raw) - 10_000))
            spoilt[at : at + 200] = rng.integers(0, 256, 200, dtype=np.uint8).tobytes()
            spoilt[at + 50 : at + 53] = b"\xa3\x95" + bytes([raw[at + 2]])  # a false header
        _walks_agree(bytes(spoilt))
        _walks_agree(raw[: len(raw) // 2 + 17])
        _walks_agree(raw + b"\x00" * 1000)


def test_records_at_odd_offsets_decode_like_struct(tmp_path: Path) -> None:
    """Records start at any byte offset (unaligned): the strided gather gives struct's values."""
    path = tmp_path / "odd.bin"
    n = 1000
    with DataFlashWriter(path) as w:
        w.add_format(100, "ATT", "Qcf", "TimeUS,Roll,Yaw")
        w.add_format(101, "ODD", "B", "V")  # 4-byte records shift the next ATT by one byte
        for i in range(n):
            w.write("ATT", i, (i % 1800 - 900) / 100.0, i * 0.5)
            w.write("ODD", i % 256)
    raw = path.read_bytes()
    df = DataFlashLog(path)
    offs = df.offsets("ATT")
    assert len(offs) == n and len({int(o) % 8 for o in offs}) == 8  # every alignment
    expect = [struct.unpack_from("<Qhf", raw, int(o) + 3) for o in offs]
    cols = df.columns("ATT")
    assert cols["TimeUS"].tolist() == [e[0] for e in expect]
    assert cols["Roll"].tolist() == [e[1] / 100.0 for e in expect]
    assert cols["Yaw"].tolist() == [float(np.float32(e[2])) for e in expect]
    assert df.time_us("ATT").tolist() == [e[0] for e in expect]
    assert df.columns("ODD")["V"].tolist() == [i % 256 for i in range(n)]
