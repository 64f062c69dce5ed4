"""Parity with pymavlink's DFReader on every real log: same counts, identical values.

pymavlink is read once per log per session (about 0.15 s a log) and compared exactly: our 'f'
fields are float32 widened to float64 like pymavlink's, and c/C/e/E/L are divided like its."""

from __future__ import annotations

import functools
import math
from pathlib import Path

import numpy as np
import pytest
from pymavlink import DFReader

from monitor.logs.dataflash import DataFlashLog
from monitor.logs.decode import DEG, decode_log

TYPES = ["ATT", "RATE", "XKF1", "XKF4", "NKF1", "ESC", "RCOU", "PARM", "EV", "MSG"]
REAL_LOGS = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real_logs"
LOGS = sorted(p.name for p in REAL_LOGS.glob("*.bin")) or ["<real logs absent>"]


@functools.cache
def _pymavlink(path: Path) -> dict[str, list[dict[str, object]]]:
    """Rows per type, plus "_order": every row in file order (for the primary-core check)."""
    reader = DFReader.DFReader_binary(str(path), zero_time_base=False)
    out: dict[str, list[dict[str, object]]] = {"_order": []}
    while (m := reader.recv_match(type=TYPES)) is not None:
        row = m.to_dict()
        out.setdefault(m.get_type(), []).append(row)
        out["_order"].append(row)
    reader.close()
    return out


@functools.cache
def _ours(path: Path) -> DataFlashLog:
    return DataFlashLog(path)


def _identical(theirs: list[object], ours: list[object]) -> bool:
    return len(theirs) == len(ours) and all(
        a == b or (isinstance(a, float) and math.isnan(a) and math.isnan(b))  # type: ignore[arg-type]
        for a, b in zip(theirs, ours, strict=True)
    )


@pytest.mark.parametrize("name", LOGS)
def test_counts_and_values_match_pymavlink(real_logs_dir: Path, name: str) -> None:
    path = real_logs_dir / name
    theirs, df = _pymavlink(path), _ours(path)
    ekf = "XKF1" if "XKF1" in theirs else "NKF1"
    for kind in ("ATT", "RATE", ekf, "RCOU", "PARM", "ESC"):
        if kind == "ESC" and "ESC" not in theirs:
            assert "ESC" not in df, name
            continue
        rows = theirs[kind]
        assert df.counts[kind] == len(rows), (name, kind)
        cols = df.columns(kind)
        assert set(cols) == set(rows[0]) - {"mavpackettype"}
        for col, values in cols.items():
            assert _identical([r[col] for r in rows], values.tolist()), (name, kind, col)
    assert df.params == {str(r["Name"]): r["Value"] for r in theirs["PARM"]}


@pytest.mark.parametrize("name", LOGS)
def test_canonical_streams_are_pymavlink_values_scaled(real_logs_dir: Path, name: str) -> None:
    """decode_log's streams are exactly pymavlink's field values times the table's scale."""
    path = real_logs_dir / name
    theirs, data = _pymavlink(path), decode_log(_ours(path))
    att = theirs["ATT"]
    t0 = _ours(path).t0_us
    np.testing.assert_array_equal(
        data.streams["attitude"].t_s, [(int(r["TimeUS"]) - t0) / 1e6 for r in att]
    )  # type: ignore[call-overload]
    for fld, col in (("roll", "Roll"), ("pitch", "Pitch"), ("yaw", "Yaw")):
        np.testing.assert_array_equal(
            data.streams["attitude"].values[fld], [float(r[col]) * DEG for r in att]
        )  # type: ignore[arg-type]
    for fld, col in (("p", "R"), ("q", "P"), ("r", "Y")):
        np.testing.assert_array_equal(
            data.streams["rates"].values[fld], [float(r[col]) * DEG for r in theirs["RATE"]]
        )  # type: ignore[arg-type]
    np.testing.assert_array_equal(
        data.streams["motors"].values["c1"], [float(r["C1"]) for r in theirs["RCOU"]]
    )  # type: ignore[arg-type]
    if "XKF1" in theirs:  # the primary core's records: the latest XKF4.PI before each
        pi: int | None = None
        lowest = min(int(r["C"]) for r in theirs["XKF1"])  # type: ignore[call-overload]
        expected = []
        for r in theirs["_order"]:
            if r["mavpackettype"] == "XKF4":
                pi = int(r["PI"])  # type: ignore[call-overload]
            elif r["mavpackettype"] == "XKF1" and int(r["C"]) == (lowest if pi is None else pi):  # type: ignore[call-overload]
                expected.append(float(r["PN"]))  # type: ignore[arg-type]
        np.testing.assert_array_equal(data.streams["ekf"].values["pn"], expected)
        assert len(expected) >= len(theirs["XKF1"]) // 2
    else:
        np.testing.assert_array_equal(
            data.streams["ekf"].values["pn"], [float(r["PN"]) for r in theirs["NKF1"]]
        )  # type: ignore[arg-type]
    if "ESC" in theirs:
        for inst in range(6):
            rpm = [float(r["RPM"]) for r in theirs["ESC"] if r["Instance"] == inst]  # type: ignore[arg-type]
            np.testing.assert_array_equal(data.streams[f"esc{inst + 1}"].values["rpm"], rpm)
